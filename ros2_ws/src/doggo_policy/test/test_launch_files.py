"""The XML launch files reference only declared executables and declared parameters.

No launch_ros here (not on PyPI): the files are parsed with ElementTree.  For every ``<node>``:
its ``exec`` must be a console_scripts entry of package ``pkg``'s setup.py, the entry's module
must exist, and each ``<param>`` must be a parameter of the module's ``INTERFACE`` (the
dataclass every node declares its parameters with, ``doggo_policy.node_params``).
``use_sim_time`` is declared by rclpy itself.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2]  # ros2_ws/src
LAUNCH = Path(__file__).resolve().parents[1] / "launch"
LAUNCH_FILES = ("sim.launch.xml", "rig.launch.xml")
RCLPY_PARAMETERS = {"use_sim_time"}
EXPECTED_NODES = {
    "sim.launch.xml": {
        ("doggo_sim", "sim_node"),
        ("doggo_policy", "balance"),
        ("doggo_policy", "tilt_monitor"),
        ("doggo_policy", "record"),
    },
    "rig.launch.xml": {
        ("doggo_hw", "imu_node"),
        ("doggo_hw", "odrive_node"),
        ("bench_driver", "bench_node"),
        ("doggo_policy", "balance"),
        ("doggo_policy", "tilt_monitor"),
    },
}


def console_scripts(package: str) -> dict[str, str]:
    """console_scripts of ``ros2_ws/src/PKG/setup.py`` as {exec: module}, read with ast."""
    tree = ast.parse((SRC / package / "setup.py").read_text())
    out: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    for elt in getattr(value, "elts", []):
                        name, target = (s.strip() for s in ast.literal_eval(elt).split("=", 1))
                        out[name] = target.split(":")[0].strip()
    return out


def interface_parameters(module: str) -> set[str]:
    """The parameters of a module's ``INTERFACE`` (:class:`doggo_policy.node_params.NodeInterface`)."""
    interface = getattr(importlib.import_module(module), "INTERFACE", None)
    if interface is None or interface.parameters is None:
        return set()
    return {f.name for f in dataclasses.fields(interface.parameters)}


def launch_nodes(name: str) -> list[tuple[str, str, list[str]]]:
    root = ET.parse(LAUNCH / name).getroot()
    assert root.tag == "launch"
    return [
        (n.get("pkg", ""), n.get("exec", ""), [p.get("name", "") for p in n.iter("param")])
        for n in root.iter("node")
    ]


def all_nodes() -> list[tuple[str, str, str, list[str]]]:
    return [(f, *node) for f in LAUNCH_FILES for node in launch_nodes(f)]


@pytest.mark.parametrize("launch_file", LAUNCH_FILES)
def test_launch_file_structure(launch_file: str) -> None:
    """Expected nodes present; every $(var x) has an <arg name="x">; no unknown tags."""
    text = (LAUNCH / launch_file).read_text()
    root = ET.fromstring(text)
    assert {(p, e) for p, e, _ in launch_nodes(launch_file)} == EXPECTED_NODES[launch_file]
    args = {a.get("name") for a in root.iter("arg")}
    used = set(re.findall(r"\$\(var ([A-Za-z_][A-Za-z0-9_]*)\)", text))
    assert used <= args, f"undeclared launch args: {used - args}"
    assert {el.tag for el in root.iter()} <= {"launch", "arg", "node", "param"}
    for node in root.iter("node"):
        for param in node.iter("param"):
            assert param.get("name") and param.get("value") is not None


@pytest.mark.parametrize(
    ("launch_file", "pkg", "exe", "params"),
    all_nodes(),
    ids=[f"{f}:{p}/{e}" for f, p, e, _ in all_nodes()],
)
def test_node_exec_and_params_declared(
    launch_file: str, pkg: str, exe: str, params: list[str]
) -> None:
    scripts = console_scripts(pkg)
    assert exe in scripts, f"{launch_file}: {pkg} has no console_scripts entry {exe!r}"
    module = SRC / pkg / (scripts[exe].replace(".", "/") + ".py")
    assert module.is_file(), f"{launch_file}: {pkg} {exe}: module {module} is not written yet"
    declared = interface_parameters(scripts[exe]) | RCLPY_PARAMETERS
    missing = [p for p in params if p not in declared]
    assert not missing, f"{launch_file}: {pkg} {exe} does not declare {missing} ({module})"
