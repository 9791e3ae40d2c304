"""rig.launch.xml gives imu_node its parameter files (the package's and level_imu's output)."""

from __future__ import annotations

import re
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from doggo_hw import level_imu

PKG = Path(__file__).resolve().parents[1]
RIG_LAUNCH = PKG.parent / "doggo_policy" / "launch" / "rig.launch.xml"


def _resolve(text: str, args: dict[str, str]) -> str:
    """The launch substitutions this file uses: $(var x) and $(find-pkg-share doggo_hw)."""
    text = text.replace("$(find-pkg-share doggo_hw)", str(PKG))
    return re.sub(r"\$\(var ([A-Za-z_]\w*)\)", lambda m: args[m.group(1)], text)


def _imu_params_files(overrides: dict[str, str]) -> list[Path]:
    root = ET.parse(RIG_LAUNCH).getroot()
    args: dict[str, str] = {}
    for arg in root.iter("arg"):
        args[arg.get("name")] = _resolve(overrides.get(arg.get("name"), arg.get("default")), args)
    (node,) = [n for n in root.iter("node") if n.get("exec") == "imu_node"]
    words = shlex.split(_resolve(node.get("ros_args", ""), args))
    return [Path(words[i + 1]) for i, w in enumerate(words) if w == "--params-file"]


def test_rig_launch_loads_imu_node_yaml_then_the_level_imu_output(tmp_path: Path) -> None:
    """Item 9: by default the package's config/imu_node.yaml reaches the launched imu_node;
    imu_mount:= puts level_imu's mount_rpy after it (a later --params-file wins)."""
    files = _imu_params_files({})
    assert files and all(f == PKG / "config" / "imu_node.yaml" for f in files), files
    params = yaml.safe_load(files[0].read_text())["imu_node"]["ros__parameters"]
    assert "mount_rpy" in params and "calibration_file" in params
    mount = tmp_path / "imu_mount.yaml"
    level_imu.write_params(mount, [0.01, -0.02, 0.0])
    files = _imu_params_files({"imu_mount": str(mount)})
    assert files == [PKG / "config" / "imu_node.yaml", mount]
    written = yaml.safe_load(mount.read_text())
    node_name = ET.parse(RIG_LAUNCH).getroot().find("node[@exec='imu_node']").get("name")
    assert written[node_name]["ros__parameters"]["mount_rpy"] == [0.01, -0.02, 0.0]
