"""``analyze``: bags of sim runs (written in the recorder's format) back to the evaluation's
numbers, the Table 4 row beside the paper's, and a clear one-line error for each bad bag."""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench_driver.profiles import make_profile
from doggo_sim.experiments.evaluate import RunSpec, run_one
from doggo_sim.physics.world import DoggoWorld
from doggo_sim.rig_data.analyze import main
from doggo_sim.rig_data.bag_writer import write_bag
from doggo_sim.rig_data.episode_trace import episode_trace
from doggo_sim.rig_data.sim_params import SimParams
from doggo_sim.rig_data.sim_run import policy_controller, run_sim
from doggo_sim.rig_data.trace import Trace

REPO_ROOT = Path(__file__).resolve().parents[4]
SECONDS = 3.0
SETTINGS = {"delta_deg_s": "100.0", "epsilon_deg": "90.0"}


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    """A policy run (MCAP) and a held run (sqlite3) at 100:90, a held run at 50:45."""
    d = tmp_path_factory.mktemp("bags")
    prof = make_profile(mode="sine", delta_deg_s=100.0, epsilon_deg=90.0)
    eg = run_sim(DoggoWorld(), prof, SimParams(), policy_controller(), SECONDS, SETTINGS)
    cg = run_sim(DoggoWorld(), prof, SimParams(), None, SECONDS, SETTINGS)
    other = make_profile(mode="sine", delta_deg_s=50.0, epsilon_deg=45.0)
    cg_other = run_sim(DoggoWorld(), other, SimParams(), None, SECONDS,
                       {"delta_deg_s": "50.0", "epsilon_deg": "45.0"})  # fmt: skip
    return {
        "eg": write_bag(eg, d / "eg"),
        "cg": write_bag(cg, d / "cg", storage="sqlite3"),
        "cg_other": write_bag(cg_other, d / "cg_other"),
        "trace": eg,  # type: ignore[dict-item]  # the fixture also hands over the Trace
        "dir": d,
    }


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_analyze_matches_the_in_process_evaluation(tmp_path, capsys):
    spec = RunSpec(100.0, 90.0, "EG", seed=3, seconds=SECONDS)
    expected = run_one(spec)
    bag = write_bag(episode_trace(spec), tmp_path / "eval_bag")
    rc, _, err = _run([bag, "--skip-s", "0", "--out-dir", tmp_path / "out", "--no-figures"], capsys)
    assert rc == 0, err
    tilts = json.loads((tmp_path / "out" / "analysis.json").read_text())["bags"][0]["tilts"]
    assert tilts["robot"]["mean_deg"] == pytest.approx(expected.mean_tilt_deg, abs=0.05)
    assert tilts["bench"]["mean_deg"] == pytest.approx(expected.mean_bench_tilt_deg, abs=0.05)
    assert tilts["eta_pf_percent"] == pytest.approx(expected.eta_pf, abs=0.5)
    assert tilts["robot"]["samples"] == round(SECONDS * 100)


def test_table4_row_beside_the_paper_and_the_figures(bags, tmp_path, capsys):
    out = tmp_path / "out"
    rc, stdout, err = _run([bags["eg"], "--held", bags["cg"], "--skip-s", "1", "--out-dir", out],
                           capsys)  # fmt: skip
    assert rc == 0, err
    doc = json.loads((out / "analysis.json").read_text())
    b = doc["bags"][0]
    ours, paper = b["table4"]["ours"], b["table4"]["paper"]
    assert paper["PF"]["mean_deg"] == 5.25 and paper["eta_cg_percent"] == 78.53  # Tables 1-2
    cg, eg, pf = ours["CG"]["mean_deg"], ours["EG"]["mean_deg"], ours["PF"]["mean_deg"]
    assert ours["eta_cg_percent"] == pytest.approx(100 * (cg - eg) / cg)
    assert ours["cg_over_pf"] == pytest.approx(cg / pf)
    assert eg < 0.5 * pf < cg  # the policy levels the trunk; held, it tilts with the bench
    assert b["timing"]["control"]["period_s"]["median"] == pytest.approx(0.01, abs=1e-6)
    assert b["tracking"]["samples"] > 150 and b["hold_commands"]["nominal_commands"] == 0
    assert all(v["late"] == 0 for v in b["timing"]["topics"].values())
    for name in b["figures"]:
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert len(b["figures"]) == 3 and "eta_CG" in (out / "summary.md").read_text()
    assert "eta_CG" in stdout


def _assert_one_line_error(rc: int, err: str, bag: Path, what: str) -> None:
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(bag) in lines[0] and what in lines[0], lines[0]


def test_held_bag_of_another_condition_is_refused(bags, tmp_path, capsys):
    rc, _, err = _run([bags["eg"], "--held", bags["cg_other"], "--out-dir", tmp_path], capsys)
    _assert_one_line_error(rc, err, bags["cg_other"], "another condition")


def _truncated(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    mcap = next(dst.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    return dst


def _unindexed(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    (dst / "metadata.yaml").unlink()  # what a SIGKILLed recorder leaves
    return dst


def _gap(trace: Trace) -> Trace:
    keep = (trace.t < 2.2) | (trace.t > 2.5)
    fields = ("t", "trunk_quat", "bench_quat", "strokes", "q", "dq", "tau", "command")
    return replace(trace, **{f: getattr(trace, f)[keep] for f in fields})


@pytest.mark.parametrize(
    "case, what",
    [
        ("missing", "no such bag"),
        ("truncated", "cannot be read"),
        ("unindexed", "cannot be read"),
        ("empty", "empty"),
        ("no_imu", "no /imu/data"),
        ("gap", "gap of 0.3"),
    ],
)
def test_bad_bags_get_one_line_and_exit_2(bags, tmp_path, capsys, case, what):
    d = tmp_path / case
    make = {
        "missing": lambda: d,
        "truncated": lambda: _truncated(bags["eg"], d),
        "unindexed": lambda: _unindexed(bags["eg"], d),
        "empty": lambda: write_bag(replace(bags["trace"], t=np.zeros(0)), d),
        "no_imu": lambda: write_bag(bags["trace"], d, skip=("imu",)),
        "gap": lambda: write_bag(_gap(bags["trace"]), d),
    }
    bag = make[case]()
    rc, _, err = _run([bag, "--out-dir", tmp_path / "out"], capsys)
    _assert_one_line_error(rc, err, bag, what)


def test_installed_executable_reports_a_bad_bag(tmp_path):
    """The console script (what ``ros2 run doggo_sim analyze`` starts) exits 2 in one line."""
    exe = REPO_ROOT / "ros2_ws" / "install" / "doggo_sim" / "lib" / "doggo_sim" / "analyze"
    assert exe.exists(), "not installed: run scripts/setup.sh"
    p = subprocess.run([str(exe), str(tmp_path / "nope")], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "no such bag" in p.stderr
