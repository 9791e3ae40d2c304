"""Every offline tool answers bad input in one line on stderr and exit status 2, never a
traceback: run as a user runs them, from the install space."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

INSTALL = Path(__file__).resolve().parents[3] / "install" / "doggo_sim" / "lib" / "doggo_sim"


def _bad_inputs(tmp: Path) -> dict[str, list[str]]:
    (tmp / "garbage.pt").write_bytes(b"not a TorchScript archive")
    (tmp / "broken.yaml").write_text("sac: {gamma: 0.5\nseed: 1\n")
    (tmp / "typo.yaml").write_text("sac: {gama: 0.5}\n")
    (tmp / "a_file").write_text("")
    (tmp / "sim_params.yaml").write_text("motor_strenght: 0.9\n")  # an identify overlay, misspelt
    (tmp / "sim_params_broken.yaml").write_text("trunk_mass_kg: [4.0\n")
    (tmp / "ok.yaml").write_text("motor_strength: 0.9\n")
    (tmp / "train_overlay.yaml").write_text(
        f"env: {{sim_params: {tmp / 'sim_params.yaml'}}}\nrandomization: {{enabled: false}}\n"
    )
    (tmp / "train_randomised.yaml").write_text(f"env: {{sim_params: {tmp / 'ok.yaml'}}}\n")
    bad, broken = (
        ["--sim-params", str(tmp / "sim_params.yaml")],
        str(tmp / "sim_params_broken.yaml"),
    )
    return {
        "train: YAML syntax error": ["train", "--config", str(tmp / "broken.yaml")],
        "train: unknown key": ["train", "--config", str(tmp / "typo.yaml")],
        "train: run dir is a file": ["train", "--run-dir", str(tmp / "a_file")],
        "report: out dir cannot be created": ["report", "--out-dir", "/proc/no/such/dir"],
        "report: not a policy file": ["report", "--policy", str(tmp / "garbage.pt")],
        "distill: not a policy file": ["distill", "--policy", str(tmp / "garbage.pt")],
        "distill: no such policy": ["distill", "--policy", str(tmp / "missing.pt")],
        "evaluate: bad condition": ["evaluate", "--conditions", "100-90"],
        "evaluate: not a policy file": ["evaluate", "--policy", str(tmp / "garbage.pt")],
        "evaluate: bad sim params": ["evaluate", *bad],
        "evaluate: sim params not YAML": ["evaluate", "--sim-params", broken],
        "evaluate: no such sim params": ["evaluate", "--sim-params", str(tmp / "missing.yaml")],
        "report: bad sim params": ["report", *bad],
        "report: no such sim params": ["report", "--sim-params", str(tmp / "missing.yaml")],
        "report: unknown compare engine": ["report", "--compare-engine", "bullet"],
        "report: compare engine is the engine": ["report", "--compare-engine", "pybullet"],
        "emulated_rig: bad sim params": ["emulated_rig", *bad],
        "emulated_rig: sim params not YAML": ["emulated_rig", "--sim-params", broken],
        "train: bad env.sim_params": ["train", "--config", str(tmp / "train_overlay.yaml")],
        "train: env.sim_params with randomisation": [
            "train",
            "--config",
            str(tmp / "train_randomised.yaml"),
        ],
        "train: --sim-params not YAML": ["train", "--sim-params", broken],
        "replay: sim params not YAML": ["replay", str(tmp), "--sim-params", broken],
        "identify: sim params not YAML": ["identify", str(tmp), "--sim-params", broken],
        "acceptance: unknown engine": ["acceptance", "--engine", "bullet"],
        "acceptance: a screened seed": ["acceptance", "--seeds", "0"],
    }


@pytest.mark.parametrize(
    "case",
    [
        "train: YAML syntax error",
        "train: unknown key",
        "train: run dir is a file",
        "report: out dir cannot be created",
        "report: not a policy file",
        "distill: not a policy file",
        "distill: no such policy",
        "evaluate: bad condition",
        "evaluate: not a policy file",
        "evaluate: bad sim params",
        "evaluate: sim params not YAML",
        "evaluate: no such sim params",
        "report: bad sim params",
        "report: no such sim params",
        "report: unknown compare engine",
        "report: compare engine is the engine",
        "emulated_rig: bad sim params",
        "emulated_rig: sim params not YAML",
        "train: bad env.sim_params",
        "train: env.sim_params with randomisation",
        "train: --sim-params not YAML",
        "replay: sim params not YAML",
        "identify: sim params not YAML",
        "acceptance: unknown engine",
        "acceptance: a screened seed",
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, case: str) -> None:
    tool, *args = _bad_inputs(tmp_path)[case]
    out_dir = ["--output", str(tmp_path / "out.pt")] if tool == "distill" else []
    done = subprocess.run(
        [str(INSTALL / tool), *args, *out_dir],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert done.returncode == 2, (case, done.returncode, done.stderr[-1500:])
    assert "Traceback" not in done.stderr, done.stderr[-1500:]
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith(f"{tool}: error:"), last
    if "sim params" in case or "sim_params" in case:  # the overlay is named, and what is wrong
        assert "sim_params" in last or "--sim-params" in last, last
        assert (
            ("motor_strenght" in last)
            or ("No such file" in last)
            or ("line" in last)
            or ("randomisation" in last)
        ), last


def test_an_output_dir_is_checked_without_being_left_behind(tmp_path: Path) -> None:
    """A bad config must not leave an empty run directory: the check creates and removes it."""
    import argparse

    from doggo_sim.cli import output_dir

    assert output_dir(str(tmp_path / "a" / "b")) == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(argparse.ArgumentTypeError, match="cannot create"):
        output_dir(str(tmp_path / "file" / "x"))
