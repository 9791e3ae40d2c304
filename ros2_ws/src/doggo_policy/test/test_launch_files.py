"""The XML launch files reference only declared executables and declared parameters.

No launch_ros here (not on PyPI): the files are parsed with ElementTree.  For every ``<node>``:
its ``exec`` must be a console_scripts entry of package ``pkg``'s setup.py, the entry's module
must exist, and each ``<param>`` must be declared in that module (``declare_parameter("x", ...)``
directly or through an alias such as ``declare = self.declare_parameter``, or
``declare_parameters``, or every field of a config dataclass declared through
``ros_util.parameter_defaults(Config())``; where a module declares names from variables, a string
constant equal to the name in that module counts).  ``use_sim_time`` is declared by rclpy itself.  Nodes of
modules not written yet fail here on purpose.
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


def declared_parameters(source: str) -> set[str]:
    """Parameter names a node module declares (see the module docstring)."""
    tree = ast.parse(source)
    declare_names = {"declare_parameter"}
    for node in ast.walk(tree):  # aliases: declare = self.declare_parameter
        if (
            isinstance(node, ast.Assign)
            and isinstance(node.value, ast.Attribute)
            and node.value.attr == "declare_parameter"
        ):
            declare_names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    names: set[str] = set()
    dynamic = False
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        func = node.func
        fname = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
        first = node.args[0]
        if fname in declare_names:
            if isinstance(first, ast.Constant) and isinstance(first.value, str):
                names.add(first.value)
            else:
                dynamic = True
        elif fname == "declare_parameters" and len(node.args) >= 2:
            for elt in getattr(node.args[1], "elts", []):
                head = elt.elts[0] if isinstance(elt, ast.Tuple) else elt
                if isinstance(head, ast.Constant) and isinstance(head.value, str):
                    names.add(head.value)
                else:
                    dynamic = True
    if dynamic:
        names |= {
            n.value
            for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str)
        }
    return names


def config_classes(source: str) -> set[str]:
    """Names of the config dataclasses a module declares through ``parameter_defaults(Cls())``."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call) or not node.args:
            continue
        func = node.func
        fname = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
        first = node.args[0]
        if fname == "parameter_defaults" and isinstance(first, ast.Call):
            out.add(getattr(first.func, "id", ""))
    return out


def dataclass_parameters(module: str, source: str) -> set[str]:
    """The fields of the config dataclasses of :func:`config_classes`, read from the module."""
    classes = config_classes(source)
    if not classes:
        return set()
    mod = importlib.import_module(module)
    return {f.name for c in classes for f in dataclasses.fields(getattr(mod, c))}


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
    source = module.read_text()
    from_config = dataclass_parameters(scripts[exe], source) | interface_parameters(scripts[exe])
    declared = declared_parameters(source) | from_config | RCLPY_PARAMETERS
    missing = [p for p in params if p not in declared]
    assert not missing, f"{launch_file}: {pkg} {exe} does not declare {missing} ({module})"


def test_declared_parameters_parser() -> None:
    """The parser finds direct, aliased and plural declarations and nothing else."""
    src = (
        "class N:\n"
        "    def __init__(self):\n"
        "        self.declare_parameter('a', 1)\n"
        "        declare = self.declare_parameter\n"
        "        declare('b', 2.0)\n"
        "        self.declare_parameters('', [('c', 1), ('d', 2)])\n"
        "        print('e')\n"
    )
    assert declared_parameters(src) == {"a", "b", "c", "d"}


def test_config_dataclass_parameters_are_read() -> None:
    """A node declaring from its config dataclass has those fields, and only those, counted."""
    src = "p = ros_util.parameter_defaults(SimNodeConfig(), wait_for_nodes=None)\n"
    assert config_classes(src) == {"SimNodeConfig"}
    fields = dataclass_parameters("doggo_sim.node.sim_node", src)
    assert {"delta_deg_s", "epsilon_deg", "seed", "wait_for_nodes"} <= fields
    assert "policy" not in fields
