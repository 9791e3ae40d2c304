"""The bench port is the Due's udev name, never a ``ttyACM`` number an ODrive can take."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[4]
RULES = REPO / "docker" / "udev" / "99-doggo.rules"
RIG_LAUNCH = REPO / "ros2_ws" / "src" / "doggo_policy" / "launch" / "rig.launch.xml"
DUE_NATIVE = ("2341", "003e")


def udev_symlinks() -> dict[str, tuple[str, str]]:
    """{symlink: (idVendor, idProduct)} of the tty rules."""
    out = {}
    for line in RULES.read_text().splitlines():
        if line.lstrip().startswith("#") or 'SUBSYSTEM=="tty"' not in line:
            continue
        vid = re.search(r'ATTRS\{idVendor\}=="(\w+)"', line)
        pid = re.search(r'ATTRS\{idProduct\}=="(\w+)"', line)
        for link in re.findall(r'SYMLINK\+="([^"]+)"', line):
            out[link] = (vid.group(1) if vid else "", pid.group(1) if pid else "")
    return out


def node_default_port() -> str:
    """The default of bench_node's ``port`` parameter (its declaration, no rclpy)."""
    from bench_driver.bench_params import BenchNodeParams
    from doggo_policy import node_params

    (port,) = [f.default for f in node_params.fields(BenchNodeParams) if f.name == "port"]
    return port


def test_udev_names_the_due_native_port() -> None:
    links = udev_symlinks()
    assert links.get("bench_due") == DUE_NATIVE
    assert sum(v == DUE_NATIVE for v in links.values()) == 1


def test_node_and_rig_launch_default_to_the_udev_name() -> None:
    assert node_default_port() == "/dev/bench_due"
    args = {a.get("name"): a.get("default") for a in ET.parse(RIG_LAUNCH).getroot().iter("arg")}
    assert args["port"] == "/dev/bench_due"
    for port in (node_default_port(), args["port"]):
        assert "ttyACM" not in port
