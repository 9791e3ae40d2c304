"""node_params on a real rclpy node: declaration, start checks, on-set checks, the README table."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from doggo_policy import node_params
from doggo_policy.node_params import param


@dataclass(frozen=True)
class ExampleParams:
    port: str = param("/dev/ttyACM0", "serial device")
    rate_hz: float = param(100.0, "publish rate", unit="Hz", check=node_params.positive)
    gain: float = param(0.5, "a gain", read_only=False, check=node_params.in_range(0.0, 1.0))
    names: tuple[str, ...] = param(("a", "b"), "joint names")
    offsets: tuple[float, ...] = param((), "offsets", unit="rad", ros_type="double_array")
    mode: str = param("auto", "mode", read_only=False, check=node_params.one_of("auto", "manual"))


@pytest.fixture
def context(ros_domain: int):
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def make_node(context, overrides: dict[str, object] | None = None) -> Node:
    params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
    return Node("example", context=context, parameter_overrides=params)


def test_declare_returns_typed_start_values(context) -> None:
    node = make_node(context, {"rate_hz": 50, "offsets": [0.1, -0.2]})
    values = node_params.declare(node, ExampleParams)
    assert values == ExampleParams(rate_hz=50.0, offsets=(0.1, -0.2))
    assert isinstance(values.rate_hz, float) and isinstance(values.names, tuple)
    desc = node.describe_parameter("rate_hz")
    assert desc.description == "publish rate [Hz]" and desc.read_only
    assert not node.describe_parameter("gain").read_only
    node.destroy_node()


def test_a_bad_start_value_names_the_parameter(context) -> None:
    node = make_node(context, {"rate_hz": -1.0})
    with pytest.raises(ValueError, match=r"rate_hz must be a finite number > 0, got -1.0"):
        node_params.declare(node, ExampleParams)
    node.destroy_node()


def test_writable_values_are_checked_on_set_and_read_only_ones_refused(context) -> None:
    node = make_node(context)
    node_params.declare(node, ExampleParams)
    bad = node.set_parameters([Parameter("gain", value=1.5)])[0]
    assert not bad.successful and "gain must be in [0, 1]" in bad.reason
    text = node.set_parameters([Parameter("gain", value="high")])[0]
    assert not text.successful and "gain must be a number" in text.reason
    assert not node.set_parameters([Parameter("mode", value=3)])[0].successful  # typed: a string
    assert node.set_parameters([Parameter("mode", value="manual")])[0].successful
    assert node.set_parameters([Parameter("gain", value=0.25)])[0].successful
    assert not node.set_parameters([Parameter("rate_hz", value=10.0)])[0].successful
    now = node_params.current(node, ExampleParams)
    assert (now.gain, now.mode, now.rate_hz) == (0.25, "manual", 100.0)
    node.destroy_node()


def test_a_field_not_made_by_param_is_refused() -> None:
    @dataclass(frozen=True)
    class Plain:
        x: int = 1

    with pytest.raises(TypeError, match=r"'x' was not made with node_params\.param"):
        node_params.fields(Plain)
    with pytest.raises(ValueError, match="ros_type must be one of"):
        param((), "x", ros_type="float_list")


def test_checks() -> None:
    assert node_params.positive(float("nan")) and node_params.positive(True)
    assert node_params.positive(1e-9) is None
    assert node_params.non_negative(0) is None and node_params.non_negative(-1e-9)
    assert node_params.at_least(1)(1) is None and node_params.at_least(1)(0.5)
    assert node_params.in_range(0, 1)(1.0) is None and node_params.in_range(0, 1)(float("inf"))
    assert node_params.one_of("a")("b") == "must be one of a"


def test_interface_markdown_lists_every_parameter_and_topic() -> None:
    text = node_params.interface_markdown(
        node_params.NodeInterface(
            name="example",
            parameters=ExampleParams,
            subscribes={"/in": "std_msgs/msg/Bool"},
        )
    )
    assert text.startswith("### example\n")
    assert "| `rate_hz` | `100.0` | Hz | no | publish rate |" in text
    assert "| `gain` | `0.5` | - | yes | a gain |" in text
    assert "| `names` | `['a', 'b']` |" in text
    assert "- `/in` (std_msgs/msg/Bool)" in text
    assert "**Publishes**: none" in text
