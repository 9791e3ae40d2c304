"""The colcon workspace: package metadata, install space, ros2run, colcon test per package."""

from __future__ import annotations

import configparser
import os
import re
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from conftest import install_executable

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
INSTALL = ROOT / "ros2_ws" / "install"
PACKAGES = ("doggo_policy", "doggo_sim", "doggo_hw", "bench_driver")


def console_scripts(pkg: str) -> list[str]:
    text = (SRC / pkg / "setup.py").read_text()
    return re.findall(r'"(\w+) = [\w.]+:main"', text)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_metadata(pkg):
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == pkg
    deps = [e.text for e in root.findall("exec_depend")]
    assert "rclpy" in deps
    if pkg != "doggo_policy":
        assert "doggo_policy" in deps, "every package depends on the contract package"
    assert root.find("export/build_type").text == "ament_python"
    cfg = configparser.ConfigParser()
    cfg.read(SRC / pkg / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{pkg}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{pkg}"
    assert (SRC / pkg / "resource" / pkg).exists()
    setup = (SRC / pkg / "setup.py").read_text()
    assert "tests_require" not in setup, "ignored by setuptools 79: colcon test would run 0 tests"
    assert "extras_require" in setup


def test_hardware_packages_never_import_pybullet():
    for pkg in ("doggo_hw", "bench_driver", "doggo_policy"):
        for path in (SRC / pkg / pkg).rglob("*.py"):
            text = path.read_text()
            assert not re.search(r"^\s*(import|from)\s+(pybullet|mujoco)\b", text, re.M), path


# The layers of doggo_sim (learning/ never imports experiments/, ...) and the import cycles:
# tests/test_code_shape.py, on the workspace's resolved import graph.


@pytest.mark.parametrize(
    "name", ["balance_node.py", "policy_file.py", "observation.py", "contract.py"]
)
def test_policy_runtime_needs_no_trainer(name):
    path = SRC / "doggo_policy" / "doggo_policy" / name
    assert path.is_file(), f"{path} missing: update the list of the policy runtime's modules"
    text = path.read_text()
    assert not re.search(
        r"^\s*(import|from)\s+(stable_baselines3|pybullet|mujoco|gymnasium)", text, re.M
    ), f"{name} imports the trainer's libraries"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_entry_points_installed(pkg):
    assert (INSTALL / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg).exists()
    exes = console_scripts(pkg)
    assert exes, f"no console_scripts read from {pkg}/setup.py (is the entry format still parsed?)"
    for exe in exes:
        path = INSTALL / pkg / "lib" / pkg / exe
        assert path.exists() and os.access(path, os.X_OK), f"{path} missing"


def test_symlink_install_points_at_sources():
    """--symlink-install worked (setuptools < 80): edits in src take effect without rebuild."""
    import doggo_policy.contract as c

    assert Path(c.__file__).resolve().is_relative_to(SRC.resolve())


def test_ros2run_runs_an_installed_executable():
    out = subprocess.run(
        [str(ROOT / "scripts" / "ros2run"), "doggo_sim", "evaluate", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert "--conditions" in out.stdout


#: The offline tools of the hardware and the emulation, with a word each --help must print.
OFFLINE_TOOLS = [
    ("doggo_hw", "calibrate_imu", "--output"),
    ("doggo_hw", "level_imu", "--mount-rpy"),
    ("doggo_hw", "odrive_setup", "--serial"),
    ("doggo_sim", "emulated_rig", "offline launcher"),
    ("doggo_sim", "train_posture_q", "--episodes"),
    ("doggo_sim", "distill", "--steep-deg"),
    ("bench_driver", "gen_firmware_header", "--check"),
]


@pytest.mark.parametrize(("pkg", "exe", "word"), OFFLINE_TOOLS)
def test_offline_tool_is_an_installed_executable(pkg, exe, word):
    """``ros2 run PKG TOOL --help`` (the install space's executable) prints its usage."""
    out = subprocess.run(
        [str(install_executable(pkg, exe)), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"usage: {exe} "), out.stdout[:200]
    assert word in " ".join(out.stdout.split()), out.stdout


def test_ros2run_rejects_unknown_executable():
    out = subprocess.run(
        [str(ROOT / "scripts" / "ros2run"), "doggo_sim", "no_such_node"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode != 0
    assert "no executable 'no_such_node'" in out.stderr
    assert "available: evaluate" in out.stderr


def test_colcon_test_runs_package_tests(tmp_path):
    """`colcon test` works per package and really runs tests (not 0)."""
    env = dict(os.environ)
    out = subprocess.run(
        [
            "colcon",
            "--log-base",
            str(tmp_path / "log"),
            "test",
            "--packages-select",
            "doggo_policy",
            "--test-result-base",
            str(tmp_path / "results"),
            "--pytest-args",
            "-k",
            "metrics_kinematics",
        ],
        cwd=ROOT / "ros2_ws",
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    res = subprocess.run(
        ["colcon", "test-result", "--test-result-base", str(tmp_path / "results"), "--all"],
        cwd=ROOT / "ros2_ws",
        capture_output=True,
        text=True,
        timeout=60,
    )
    m = re.search(r"Summary: (\d+) tests, (\d+) errors, (\d+) failures", res.stdout)
    assert m, res.stdout
    assert int(m.group(1)) >= 5 and m.group(2) == "0" and m.group(3) == "0"


def test_readme_contract_table_matches_contract():
    from doggo_policy import contract

    readme = (ROOT / "README.md").read_text()
    for t in contract.TOPICS.values():
        row = f"| `{t.name}` | `{t.msg_type}` | {t.sim_publisher} | {t.rig_publisher} | {t.units} |"
        assert row in readme, f"README contract table lacks or differs on {t.name}"


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci" / "run").read_text()
    readme = (ROOT / "README.md").read_text()
    assert "scripts/test.sh" in ci and "scripts/test.sh" in readme
    test_sh = (ROOT / "scripts" / "test.sh").read_text()
    assert '"$rc" -eq 5' in test_sh, "pytest exit 5 (no tests) must fail CI"
