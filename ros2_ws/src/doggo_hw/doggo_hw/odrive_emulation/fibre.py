"""The fibre-like object tree of an emulated board (odrive 0.5.x attribute names).

What ``odrive.find_any`` returns for an :class:`~.board.EmulatedBoard`: attribute names of
``Firmware/odrive-interface.yaml`` at fw-v0.5.4.  Every property get / set and every call is
one round trip (``EmulatedBoard.access``: latency, liveness, time); sub-objects are free but
dead once the handle is lost; nodes are sealed like fibre's RemoteObject (unknown attributes
cannot be set, read-only ones raise).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from doggo_hw.odrive_emulation.axis_sim import AxisSim
from doggo_hw.odrive_emulation.firmware_config import (
    AxisCfg,
    ControllerCfg,
    EncoderCfg,
    MotorCfg,
    ObjectLostError,
)


class _Prop:
    """A remote property: each get/set is one round trip to the board."""

    def __init__(self, attr: str, *, writable: bool = True, cast: Callable | None = None) -> None:
        self.attr = attr
        self.writable = writable
        self.cast = cast

    def __get__(self, obj: _Node | None, owner: type) -> Any:
        if obj is None:
            return self
        obj._board.access(obj._gen)
        with obj._board.lock:
            return getattr(obj._target(), self.attr)

    def __set__(self, obj: _Node, value: Any) -> None:
        obj._board.access(obj._gen)
        if not self.writable:
            raise AttributeError("this attribute cannot be written to")
        value = self.cast(value) if self.cast else value
        with obj._board.lock:
            obj._on_write(self.attr, value)


class _Child:
    """A sub-object: free to access, but dead once the handle is lost."""

    def __init__(self, factory: Callable[[_Node], _Node]) -> None:
        self.factory = factory
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = "_child_" + name

    def __get__(self, obj: _Node | None, owner: type) -> Any:
        if obj is None:
            return self
        obj._board.check(obj._gen)
        child = obj.__dict__.get(self.name)
        if child is None:
            child = self.factory(obj)
            obj.__dict__[self.name] = child
        return child

    def __set__(self, obj: _Node, value: Any) -> None:
        raise AttributeError("this attribute cannot be written to")


class _Node:
    """Base of every emulated remote object (sealed like fibre's RemoteObject)."""

    # Set through object.__setattr__ (the node is sealed); declared here for the type checker.
    # ``_axis`` is None only on the board-level nodes, which never index ``_board.axes``.
    # ``_board`` is the EmulatedBoard (not imported: board.py imports this module).
    _board: Any
    _gen: int
    _axis: int

    def __init__(self, board: Any, gen: int, axis: int | None = None) -> None:
        object.__setattr__(self, "_board", board)
        object.__setattr__(self, "_gen", gen)
        object.__setattr__(self, "_axis", axis)

    def __setattr__(self, key: str, value: Any) -> None:
        if not isinstance(getattr(type(self), key, None), _Prop | _Child):
            raise AttributeError(f"Attribute {key} not found")
        object.__setattr__(self, key, value)

    def _target(self) -> Any:
        return self._board.axes[self._axis]

    def _on_write(self, attr: str, value: Any) -> None:
        setattr(self._target(), attr, value)

    def _call(self) -> AxisSim:
        self._board.access(self._gen)
        return self._board.axes[self._axis]

    def _child(self, cls: type[_Node]) -> _Node:
        return cls(self._board, self._gen, self._axis)


class _ConfigNode(_Node):
    """An axis ``*.config`` object: one property per field of its section's dataclass."""

    _section = ""

    def _target(self) -> Any:
        return getattr(self._board.axes[self._axis], self._section)

    def _on_write(self, attr: str, value: Any) -> None:
        self._board.write_config(self._board.axes[self._axis], self._section, attr, value)


_CASTS = {"bool": bool, "int": int, "float": float}


def _config_node(name: str, section: str, cfg: type) -> type[_Node]:
    """A config node class with a cast property per field of the dataclass ``cfg``."""
    props = {f.name: _Prop(f.name, cast=_CASTS[str(f.type)]) for f in dataclasses.fields(cfg)}
    return type(name, (_ConfigNode,), {"_section": section, **props})


_MotorConfig = _config_node("_MotorConfig", "motor", MotorCfg)
_EncoderConfig = _config_node("_EncoderConfig", "encoder", EncoderCfg)
_ControllerConfig = _config_node("_ControllerConfig", "controller", ControllerCfg)
_AxisConfigNode = _config_node("_AxisConfigNode", "config", AxisCfg)


class _CurrentControl(_Node):
    Iq_measured = _Prop("iq", writable=False)


class _Motor(_Node):
    error = _Prop("motor_error", cast=int)
    is_calibrated = _Prop("is_calibrated", writable=False)
    current_control = _Child(lambda p: p._child(_CurrentControl))
    config = _Child(lambda p: p._child(_MotorConfig))


class _Encoder(_Node):
    error = _Prop("encoder_error", cast=int)
    pos_estimate = _Prop("pos", writable=False)
    vel_estimate = _Prop("vel", writable=False)
    shadow_count = _Prop("shadow_count", writable=False)
    is_ready = _Prop("is_ready", writable=False)
    index_found = _Prop("index_found", writable=False)
    config = _Child(lambda p: p._child(_EncoderConfig))


class _Controller(_Node):
    error = _Prop("controller_error", cast=int)
    input_pos = _Prop("input_pos", cast=float)
    input_vel = _Prop("input_vel", cast=float)
    config = _Child(lambda p: p._child(_ControllerConfig))


class _Axis(_Node):
    error = _Prop("error", cast=int)
    current_state = _Prop("current_state", writable=False)
    requested_state = _Prop("requested_state", cast=int)
    motor = _Child(lambda p: p._child(_Motor))
    encoder = _Child(lambda p: p._child(_Encoder))
    controller = _Child(lambda p: p._child(_Controller))
    config = _Child(lambda p: p._child(_AxisConfigNode))

    def _on_write(self, attr: str, value: Any) -> None:
        ax = self._target()
        if attr == "requested_state":
            self._board.request_state(ax, value)
        else:
            setattr(ax, attr, value)

    def watchdog_feed(self) -> None:
        """Reset this axis's watchdog timer."""
        ax = self._call()
        with self._board.lock:
            ax.wd_deadline = self._board.clock() + ax.config.watchdog_timeout
            ax.feeds += 1


class _BoardConfigNode(_Node):
    brake_resistance = _Prop("brake_resistance", cast=float)
    enable_brake_resistor = _Prop("enable_brake_resistor", cast=bool)
    dc_max_negative_current = _Prop("dc_max_negative_current", cast=float)
    dc_bus_overvoltage_trip_level = _Prop("dc_bus_overvoltage_trip_level", cast=float)

    def _target(self) -> Any:
        return self._board.config


class EmulatedODrive(_Node):
    """What ``odrive.find_any`` returns, for an :class:`~.board.EmulatedBoard`."""

    error = _Prop("odrv_error", cast=int)
    serial_number = _Prop("serial_int", writable=False)
    vbus_voltage = _Prop("vbus", writable=False)
    config = _Child(lambda p: _BoardConfigNode(p._board, p._gen))
    axis0 = _Child(lambda p: _Axis(p._board, p._gen, 0))
    axis1 = _Child(lambda p: _Axis(p._board, p._gen, 1))

    def _target(self) -> Any:
        return _BoardView(self._board)

    def _on_write(self, attr: str, value: Any) -> None:
        setattr(self._board, attr, value)

    def clear_errors(self) -> None:
        """Clear the errors of the board and of both axes (and arm the brake resistor)."""
        self._board.access(self._gen)
        with self._board.lock:
            self._board.clear_errors()

    def save_configuration(self) -> bool:
        """False while armed; otherwise the board saves and reboots: ObjectLostError."""
        self._board.access(self._gen)
        with self._board.lock:
            if not self._board.save():
                return False
        raise ObjectLostError()

    def reboot(self) -> None:
        """Reboot the board (the call never returns: ObjectLostError)."""
        self._board.access(self._gen)
        self._board.reboot()
        raise ObjectLostError()


@dataclass
class _BoardView:
    board: Any  #: the EmulatedBoard

    @property
    def odrv_error(self) -> int:
        return self.board.odrv_error

    @property
    def serial_int(self) -> int:
        return int(self.board.serial, 16)

    @property
    def vbus(self) -> float:
        return self.board.vbus
