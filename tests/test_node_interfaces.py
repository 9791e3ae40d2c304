"""Each package README's Interface section is what its nodes declare (``INTERFACE``).

The nodes declare their parameters, topics and services once (``doggo_policy.node_params``);
the READMEs show them.  This test renders every node's section and compares it with the README,
so a README can never describe other parameters than the node runs with; each node's own test
checks the running node's graph against the same ``INTERFACE`` (``RosGraph.assert_interface``).
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Sequence
from pathlib import Path

import pytest

from doggo_policy import node_params

SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
PACKAGES = ("doggo_policy", "doggo_hw", "bench_driver", "doggo_sim")
#: Executables that are ROS nodes (the rest are offline tools with flags).
NODES = {
    "doggo_policy": ("balance", "tilt_monitor", "record"),
    "doggo_hw": ("imu_node", "odrive_node"),
    "bench_driver": ("bench_node",),
    "doggo_sim": ("sim_node",),
}


def console_scripts(package: str) -> dict[str, str]:
    """``{executable: module}`` of a package's setup.py, read with ast."""
    tree = ast.parse((SRC / package / "setup.py").read_text())
    out: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and " = " in node.value:
            name, target = (s.strip() for s in node.value.split("=", 1))
            if ":" in target:
                out[name] = target.split(":")[0]
    return out


def interfaces(package: str) -> list[node_params.NodeInterface]:
    scripts = console_scripts(package)
    return [importlib.import_module(scripts[exe]).INTERFACE for exe in NODES[package]]


def readme_section(package: str) -> str:
    """The text of the README's ``## Interface`` section from its first ``### `` heading."""
    text = (SRC / package / "README.md").read_text()
    assert "\n## Interface\n" in text, f"{package}/README.md has no '## Interface' section"
    section = text.split("\n## Interface\n", 1)[1]
    section = section.split("\n## ", 1)[0]
    return section[section.index("### ") :].strip()


@pytest.mark.parametrize("package", PACKAGES)
def test_readme_interface_is_the_declared_one(package: str) -> None:
    expected = "\n".join(node_params.interface_markdown(i) for i in interfaces(package)).strip()
    root = str(SRC.parents[1])
    assert root not in expected, f"a default names this checkout ({root}): not on another machine"
    assert readme_section(package) == expected, (
        f"{package}/README.md's Interface differs from the nodes' INTERFACE; it should read:\n"
        f"{expected}"
    )


@pytest.mark.parametrize("package", PACKAGES)
def test_parameters_are_declared_one_way(package: str) -> None:
    """No module but ``node_params`` calls ``declare_parameter(s)``: every node goes through it."""
    offenders = []
    for path in sorted((SRC / package / package).rglob("*.py")):
        if path.name == "node_params.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in (
                "declare_parameter",
                "declare_parameters",
            ):
                offenders.append(f"{path.relative_to(SRC)}:{node.lineno}")
    assert not offenders, f"declare through doggo_policy.node_params.declare: {offenders}"
    for interface in interfaces(package):
        assert interface.parameters is not None, interface.name


def write_readme_sections(packages: Sequence[str]) -> None:
    """Rewrite the packages' README Interface sections from their nodes (``--write PKG ...``)."""
    for package in packages:
        path = SRC / package / "README.md"
        text = path.read_text() if path.is_file() else ""
        if "\n## Interface\n" not in text:
            print(f"{path}: no '## Interface' section; add one (a heading and a line) first")
            continue
        head, rest = text.split("\n## Interface\n", 1)
        intro = rest[: rest.index("### ")] if "### " in rest.split("\n## ", 1)[0] else "\n"
        tail = ("\n## " + rest.split("\n## ", 1)[1]) if "\n## " in rest else ""
        body = "\n".join(node_params.interface_markdown(i) for i in interfaces(package))
        path.write_text(f"{head}\n## Interface\n{intro}{body.rstrip()}\n{tail}")
        print(f"{path}: Interface section written")


if __name__ == "__main__":  # python tests/test_node_interfaces.py --write
    import sys

    if sys.argv[1:2] == ["--write"]:
        write_readme_sections(sys.argv[2:] or PACKAGES)
