"""The emulated Due's digital inputs (limit switches, e-stop): contact bounce, glitches, and the
sketch's debouncing of them.

Pins follow ArduinoCore-sam: ``pinMode(pin, INPUT_PULLUP)`` (``cores/arduino/wiring_digital.c``)
configures the pin through ``system/libsam/source/pio.c`` ``PIO_SetInput`` without
``PIO_DEBOUNCE`` / ``PIO_DEGLITCH``, so the input filter is off (``PIO_IFDR``) and every bounce
and glitch reaches the pin; ``digitalRead`` (``wiring_digital.c``) returns the pin's level now
(``PIO_Get`` on ``PIO_PDSR``); ``attachInterrupt(pin, cb, CHANGE)``
(``cores/arduino/WInterrupts.c``) clears the additional interrupt mode (``PIO_AIMDR``: both
edges) and the port's ``PIOx_Handler`` calls the pin's callback for its edge.  Here each edge
runs the callback at its own time (the handler runs within microseconds of it).

The debouncers mirror ``bench_due.ino``: :class:`EstopDebounce` is the e-stop's edge callback
plus the step ISR's hold test (``estopEdge`` / ``estopHeld`` in ``motion.ino``), and
:class:`SwitchDebounce` the control step's sampling of a limit switch (``sampleSwitches`` in
``state_machine.ino``: triggered after ``switch_debounce_ms`` of triggered reads).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable

from bench_driver import protocol as proto

#: ``cores/arduino/wiring_constants.h``.
LOW, HIGH = 0, 1
CHANGE, FALLING, RISING = 2, 3, 4
#: Switches are normally closed to GND with INPUT_PULLUP: HIGH = triggered (or a broken wire).
TRIGGERED = HIGH
#: A bouncing contact change: this many levels (new, old, new, ...) over the bounce time.
BOUNCE_LEVELS = 7
ESTOP_DEBOUNCE_S = proto.TIMING["estop_debounce_ms"] * 1e-3
SWITCH_DEBOUNCE_S = proto.TIMING["switch_debounce_ms"] * 1e-3

EdgeCallback = Callable[[float, int], None]


class InputPin:
    """One INPUT_PULLUP pin: its level over time and an optional edge interrupt."""

    def __init__(self, level: int = LOW) -> None:
        self._level = level
        self._edges: list[tuple[float, int]] = []  #: future (t, level), sorted
        self._callback: EdgeCallback | None = None
        self._mode = CHANGE

    def attach_interrupt(self, callback: EdgeCallback, mode: int = CHANGE) -> None:
        """``attachInterrupt``: ``callback(t, level)`` on each edge the mode selects."""
        if mode not in (CHANGE, FALLING, RISING):
            raise ValueError(f"interrupt mode must be CHANGE, FALLING or RISING, got {mode}")
        self._callback, self._mode = callback, mode

    def digital_read(self) -> int:
        """``digitalRead``: the level now (after :meth:`service`)."""
        return self._level

    def change(self, t: float, level: int, bounce_s: float = 0.0) -> None:
        """The contact changes to ``level`` at ``t``, chattering for ``bounce_s`` first."""
        if bounce_s < 0.0 or not math.isfinite(bounce_s):
            raise ValueError(f"bounce_s must be >= 0, got {bounce_s}")
        n = BOUNCE_LEVELS if bounce_s > 0.0 else 1
        for i in range(n):
            at = t + bounce_s * i / max(n - 1, 1)
            self._add(at, level if (n - 1 - i) % 2 == 0 else 1 - level)

    def pulse(self, t: float, level: int, width_s: float) -> None:
        """A glitch: ``level`` from ``t`` for ``width_s``, then the level before."""
        if width_s <= 0.0 or not math.isfinite(width_s):
            raise ValueError(f"width_s must be > 0, got {width_s}")
        before = self._edges[-1][1] if self._edges else self._level
        self._add(t, level)
        self._add(t + width_s, before)

    def _add(self, t: float, level: int) -> None:
        bisect.insort(self._edges, (t, level))

    def service(self, t: float) -> None:
        """Apply the edges up to ``t``, each running the interrupt callback at its time."""
        while self._edges and self._edges[0][0] <= t:
            at, level = self._edges.pop(0)
            if level == self._level:
                continue
            self._level = level
            wanted = self._mode == CHANGE or (self._mode == RISING) == (level == HIGH)
            if self._callback is not None and wanted:
                self._callback(at, level)


class EstopDebounce:
    """``estopEdge`` + ``estopHeld``: pressed once the input has read triggered for
    ``debounce_s`` since its last edge (and released likewise)."""

    def __init__(self, pin: InputPin, debounce_s: float = ESTOP_DEBOUNCE_S) -> None:
        self.debounce_s = debounce_s
        self.level = pin.digital_read()  # setup(): the level at power-on
        self.edge_t = -math.inf  # no edge yet: a button pressed at power-on trips at once
        pin.attach_interrupt(self._edge, CHANGE)

    def _edge(self, t: float, level: int) -> None:
        self.level, self.edge_t = level, t

    def held(self, t: float) -> bool:
        """The button reads pressed, debounced."""
        return self.level == TRIGGERED and t - self.edge_t >= self.debounce_s

    def released(self, t: float) -> bool:
        """The button reads released, debounced."""
        return self.level != TRIGGERED and t - self.edge_t >= self.debounce_s


class SwitchDebounce:
    """``sampleSwitches`` for one switch: triggered after ``debounce_s`` of triggered reads."""

    def __init__(self, pin: InputPin, debounce_s: float = SWITCH_DEBOUNCE_S) -> None:
        self.pin = pin
        self.debounce_s = debounce_s
        self._since: float | None = None

    def sample(self, t: float) -> bool:
        """One control step's read; True while the switch counts as triggered."""
        if self.pin.digital_read() != TRIGGERED:
            self._since = None
            return False
        if self._since is None:
            self._since = t
        return t - self._since >= self.debounce_s


class DueInputs:
    """The sketch's inputs: a lower (home) and an upper switch per axis, and the e-stop."""

    def __init__(self) -> None:
        self.lower = [InputPin() for _ in range(3)]
        self.upper = [InputPin() for _ in range(3)]
        self.estop_pin = InputPin()
        self._low = [SwitchDebounce(p) for p in self.lower]
        self._high = [SwitchDebounce(p) for p in self.upper]
        self.estop = EstopDebounce(self.estop_pin)
        self.low_now = [False, False, False]  #: debounced, at the last control step
        self.high_now = [False, False, False]

    def power_on(self) -> None:
        """setup() again (a reset): the e-stop's edge interrupt restarts from the pin's level."""
        self.estop = EstopDebounce(self.estop_pin)

    def service(self, t: float) -> None:
        """Every pin's edges up to ``t`` (the e-stop's interrupt runs at each)."""
        for pin in (*self.lower, *self.upper, self.estop_pin):
            pin.service(t)

    def sample(self, t: float) -> None:
        """The control step's switch reads (``sampleSwitches``)."""
        self.low_now = [d.sample(t) for d in self._low]
        self.high_now = [d.sample(t) for d in self._high]

    def pin(self, which: str, axis: int) -> InputPin:
        """The ``"lower"`` / ``"upper"`` switch pin of ``axis``, or the e-stop (``"estop"``)."""
        if which == "estop":
            return self.estop_pin
        if which not in ("lower", "upper") or axis not in (0, 1, 2):
            raise ValueError(f"no {which!r} switch on axis {axis!r}: lower/upper, axis 0-2")
        return (self.lower if which == "lower" else self.upper)[axis]
