"""A set of emulated boards plus a finder with the bridge's discovery signature."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from odrive.utils import Event

from doggo_hw.odrive_emulation.board import EmulatedBoard
from doggo_hw.odrive_emulation.fibre import EmulatedODrive
from doggo_hw.odrive_emulation.plant import AxisPlant, MotorPlant


class EmulatedRig:
    """Emulated boards by serial and a finder for them.

    ``wiring``: serial -> per-axis wiring (default +1, +1); ``plant_factory(serial, axis)``:
    each axis's plant (default :class:`~.plant.MotorPlant`); ``latency_s``: every access's
    time (``EmulatedBoard``); ``board_kw`` go to every :class:`EmulatedBoard`
    (``calibrated``, ``encoder_ready``).
    """

    def __init__(
        self,
        serials: Iterable[str],
        *,
        latency_s: float = 0.0,
        plant_factory: Callable[[str, int], AxisPlant | MotorPlant] | None = None,
        clock: Callable[[], float] = time.monotonic,
        poll_s: float = 0.01,
        wiring: Mapping[str, tuple[int, int]] | None = None,
        **board_kw: Any,
    ) -> None:
        self.boards: dict[str, EmulatedBoard] = {}
        wiring = {format(int(k, 16), "X"): v for k, v in (wiring or {}).items()}
        for s in serials:
            key = format(int(s, 16), "X")
            plants = (plant_factory(key, 0), plant_factory(key, 1)) if plant_factory else None
            self.boards[key] = EmulatedBoard(
                key,
                latency_s=latency_s,
                plants=plants,
                clock=clock,
                wiring=wiring.get(key, (1, 1)),
                **board_kw,
            )
        self.poll_s = poll_s

    def finder(self, serial: str, cancellation_token: Event) -> EmulatedODrive | None:
        """Block until board ``serial`` is plugged (its handle) or the token is set (None).

        Same contract as ``odrive.find_any(serial_number=..., cancellation_token=...)``.
        """
        key = format(int(serial, 16), "X")
        while not cancellation_token.is_set():
            board = self.boards.get(key)
            if board is not None and board.available():
                return board.handle()
            time.sleep(self.poll_s)
        return None

    def set_latency(self, latency_s: float) -> None:
        """Per-access latency of every board [s]."""
        for b in self.boards.values():
            b.latency_s = latency_s
