"""One way to declare a node's ROS parameters: a frozen dataclass whose fields carry metadata.

A node's parameters are the fields of one frozen dataclass; each field is made with
:func:`param`, which records the description, unit, whether the parameter is read-only and the
check a value must pass.  :func:`declare` declares them all on a node (typed by their defaults,
described in their ``ParameterDescriptor``), refuses a bad start value with a ``ValueError``
that names the parameter, registers one on-set callback that refuses bad values of the writable
ones, and returns an instance of the dataclass.  :func:`interface_markdown` renders a node's
interface (parameters, topics, services) for its package README, so the README is generated
from the same declaration the node runs, never restated.

Imports rclpy only inside :func:`declare` / :func:`current`, so launch files and tests can read
the declarations without starting ROS.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from rclpy.node import Node

Check = Callable[[Any], "str | None"]  #: value -> why it is refused, or None
T = TypeVar("T")

_META = "doggo_param"
#: ROS array types an empty-tuple default needs spelt out (``ros_type=``).
ARRAY_TYPES = ("double_array", "integer_array", "string_array", "bool_array")


@dataclass(frozen=True)
class ParamInfo:
    """What :func:`param` records of one parameter, besides its default."""

    description: str
    unit: str = ""
    read_only: bool = True
    check: Check | None = None
    ros_type: str = ""  #: one of :data:`ARRAY_TYPES`, needed only for an empty-array default

    def refusal(self, value: Any) -> str | None:
        """Why ``value`` is refused, or None."""
        return None if self.check is None else self.check(value)


def param(
    default: Any,
    description: str,
    *,
    unit: str = "",
    read_only: bool = True,
    check: Check | None = None,
    ros_type: str = "",
) -> Any:
    """A dataclass field that is a ROS parameter (read-only unless ``read_only=False``)."""
    if ros_type and ros_type not in ARRAY_TYPES:
        raise ValueError(f"ros_type must be one of {', '.join(ARRAY_TYPES)}, got {ros_type!r}")
    info = ParamInfo(description, unit, read_only, check, ros_type)
    return field(default=default, metadata={_META: info})


def info(f: dataclasses.Field) -> ParamInfo:
    """The :class:`ParamInfo` of a field made by :func:`param`; TypeError for any other field."""
    found = f.metadata.get(_META)
    if not isinstance(found, ParamInfo):
        raise TypeError(f"field {f.name!r} was not made with node_params.param()")
    return found


def fields(config: type) -> tuple[dataclasses.Field, ...]:
    """The parameter fields of a node's parameter dataclass, in declaration order."""
    found = dataclasses.fields(config)
    for f in found:
        info(f)
    return found


# --- checks ------------------------------------------------------------------------------------
def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def positive(value: Any) -> str | None:
    """Refuses anything but a finite number > 0."""
    return None if _finite(value) and value > 0 else "must be a finite number > 0"


def non_negative(value: Any) -> str | None:
    """Refuses anything but a finite number >= 0."""
    return None if _finite(value) and value >= 0 else "must be a finite number >= 0"


def at_least(low: float) -> Check:
    """A check refusing anything but a finite number >= ``low``."""

    def check(value: Any) -> str | None:
        return None if _finite(value) and value >= low else f"must be >= {low:g}"

    return check


def in_range(low: float, high: float) -> Check:
    """A check refusing anything but a finite number in the closed range [low, high]."""

    def check(value: Any) -> str | None:
        return (
            None if _finite(value) and low <= value <= high else f"must be in [{low:g}, {high:g}]"
        )

    return check


def one_of(*choices: Any) -> Check:
    """A check refusing anything but one of ``choices``."""

    def check(value: Any) -> str | None:
        return None if value in choices else f"must be one of {', '.join(map(str, choices))}"

    return check


# --- declaring on a node -----------------------------------------------------------------------
def ros_default(f: dataclasses.Field) -> Any:
    """A field's default as ROS takes it: tuples become lists, an empty array its ``Type``."""
    value = f.default
    if isinstance(value, tuple):
        value = list(value)
    if value == [] and info(f).ros_type:
        from rclpy.parameter import Parameter

        return getattr(Parameter.Type, info(f).ros_type.upper())
    return value


def _descriptor(f: dataclasses.Field):
    from rcl_interfaces.msg import ParameterDescriptor

    i = info(f)
    text = f"{i.description} [{i.unit}]" if i.unit else i.description
    # A float parameter takes an integer too (``-p rate_hz:=50``): typed dynamically, and
    # :func:`_refusal` refuses what is not a number.
    dynamic = isinstance(f.default, float)
    return ParameterDescriptor(description=text, read_only=i.read_only, dynamic_typing=dynamic)


def _refusal(f: dataclasses.Field, value: Any) -> str | None:
    """Why a ROS value of field ``f`` is refused (its type, then its check), or None."""
    if isinstance(f.default, float) and not (
        isinstance(value, (int, float)) and not isinstance(value, bool)
    ):
        return "must be a number"
    return info(f).refusal(_as_field_value(f, value))


def _as_field_value(f: dataclasses.Field, value: Any) -> Any:
    """A ROS value in the field's Python form (arrays as tuples, ints as floats where typed).

    None (an empty array declared by its type is "not initialized" in rclpy) is the default.
    """
    if value is None:
        return f.default
    if isinstance(value, (list, tuple)) or type(value).__name__ == "array":
        return tuple(value)
    if isinstance(f.default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def declare(node: Node, config: type[T]) -> T:
    """Declare every field of ``config`` on ``node``; return the start values as a ``config``.

    ValueError (``"NAME WHY, got VALUE"``) for a start value its check refuses.  Writable
    fields get an on-set check: a bad value is refused with the same reason and not applied.
    """
    values = {}
    for f in fields(config):
        value = node.declare_parameter(f.name, ros_default(f), _descriptor(f)).value
        why = _refusal(f, value)
        if why:
            raise ValueError(f"{f.name} {why}, got {value!r}")
        values[f.name] = _as_field_value(f, value)
    writable = {f.name: f for f in fields(config) if not info(f).read_only}
    if writable:
        node.add_on_set_parameters_callback(lambda ps: _check_set(writable, ps))
    return config(**values)


def _check_set(writable: Mapping[str, dataclasses.Field], parameters: list) -> Any:
    """The on-set callback: refuse a writable parameter's value that its check refuses."""
    from rcl_interfaces.msg import SetParametersResult

    for p in parameters:
        f = writable.get(p.name)
        why = None if f is None else _refusal(f, p.value)
        if why:
            return SetParametersResult(successful=False, reason=f"{p.name} {why}, got {p.value!r}")
    return SetParametersResult(successful=True)


def current(node: Node, config: type[T]) -> T:
    """The parameters' current values on ``node`` as a ``config`` (after :func:`declare`)."""
    from rclpy.exceptions import ParameterUninitializedException

    values = {}
    for f in fields(config):
        try:
            values[f.name] = _as_field_value(f, node.get_parameter(f.name).value)
        except ParameterUninitializedException:
            values[f.name] = f.default
    return config(**values)


# --- the interface, for READMEs ----------------------------------------------------------------
@dataclass(frozen=True)
class NodeInterface:
    """A node's public interface: its parameters and its topics and services with their types."""

    name: str
    parameters: type | None = None
    subscribes: Mapping[str, str] = field(default_factory=dict)  #: topic -> "pkg/msg/Type"
    publishes: Mapping[str, str] = field(default_factory=dict)
    services: Mapping[str, str] = field(default_factory=dict)  #: service -> "pkg/srv/Type"


def _cell(value: Any) -> str:
    if isinstance(value, tuple):
        value = list(value)
    return f"`{value!r}`".replace("|", "\\|")


def parameters_markdown(config: type) -> str:
    """A markdown table of a parameter dataclass: name, default, unit, writable, description."""
    rows = [
        "| parameter | default | unit | set at run time | description |",
        "|---|---|---|---|---|",
    ]
    for f in fields(config):
        i = info(f)
        writable = "no" if i.read_only else "yes"
        rows.append(
            f"| `{f.name}` | {_cell(f.default)} | {i.unit or '-'} | {writable} | {i.description} |"
        )
    return "\n".join(rows)


def _names_markdown(title: str, entries: Mapping[str, str]) -> list[str]:
    """A list of topics or services; a type followed by a remark marks an optional entry."""
    if not entries:
        return [f"**{title}**: none", ""]
    lines = []
    for name, value in entries.items():
        kind, _, remark = value.partition(" ")
        lines.append(f"- `{name}` ({kind})" + (f" {remark}" if remark else ""))
    return [f"**{title}**", "", *lines, ""]


def interface_markdown(interface: NodeInterface) -> str:
    """The README section of one node: ``### name``, its parameters, topics and services."""
    lines = [f"### {interface.name}", ""]
    if interface.parameters is not None:
        lines += ["**Parameters**", "", parameters_markdown(interface.parameters), ""]
    lines += _names_markdown("Subscribes", interface.subscribes)
    lines += _names_markdown("Publishes", interface.publishes)
    lines += _names_markdown("Services", interface.services)
    return "\n".join(lines).rstrip() + "\n"


#: Executors a node can be spun with (parameter ``executor``; :func:`ros_util.make_executor`).
EXECUTORS = ("events", "single")


def executor_param() -> Any:
    """The read-only ``executor`` field every node has: ``events`` (default) or ``single``."""
    return param(
        "events",
        "rclpy executor: events (the C++ EventsExecutor) or single (SingleThreadedExecutor)",
        check=one_of(*EXECUTORS),
    )
