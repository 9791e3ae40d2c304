"""``sweep``: trainings as separate processes on a local Ray, gathered into one table; a run
that dies is reported with its exit status, not dropped."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml

from doggo_sim.learning.sweep import main
from doggo_sim.learning.sweep_stats import first_at, interval, read_curve

TINY = {
    "total_steps": 300,
    "env": {"episode_seconds": 1.0},
    "sac": {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "net_arch": [16, 16]},
    "eval": {
        "every_steps": 150,
        "episodes": 1,
        "seconds": 0.5,
        "selection_conditions": [],
        "keep_policies": False,
    },
    "checkpoint_every_steps": 300,
}


def test_a_sweep_gathers_every_run_and_reports_a_dead_one(tmp_path: Path) -> None:
    good = tmp_path / "tiny.yaml"
    good.write_text(yaml.safe_dump(TINY))
    bad = tmp_path / "broken.yaml"  # loads for the sweep, fails in train: a run that dies
    bad.write_text(yaml.safe_dump({**TINY, "sac": {"gama": 0.5}}))
    root = tmp_path / "sweep"
    args = ["--configs", f"{good},{bad}", "--seeds", "0,1", "--out-dir", str(root)]
    assert main([*args, "--workers", "2"]) == 1  # one config's runs died
    doc = json.loads((root / "sweep.json").read_text())
    runs = {(Path(r["config"]).stem, r["seed"]): r for r in doc["runs"]}
    assert sorted(runs) == [("broken", 0), ("broken", 1), ("tiny", 0), ("tiny", 1)]
    for seed in (0, 1):
        ok, dead = runs[("tiny", seed)], runs[("broken", seed)]
        assert ok["returncode"] == 0 and ok["steps"] == 300 and len(ok["curve"]) >= 3
        assert math.isfinite(ok["final_eta_pf"])
        assert dead["returncode"] == 2 and "sac.gama" in dead["log_tail"]
    tiny = doc["configs"][str(good)]
    assert tiny["seeds"] == 2 and tiny["died"] == 0 and tiny["final_eta_pf"]["n_finite"] == 2
    assert doc["configs"][str(bad)]["died"] == 2
    text = (root / "sweep.md").read_text()
    assert "died (2)" in text and "| tiny | 0 | ok |" in text
    assert (root / "curves.png").stat().st_size > 1000
    with pytest.raises(SystemExit) as exc:  # the same runs again would mix their rows
        main([*args, "--workers", "2"])
    assert exc.value.code == 2


def test_time_bar_and_interval() -> None:
    curve = [
        {"steps": 0.0, "wall_s": 1.0, "eta_pf": -9.0, "falls": 0.0},
        {"steps": 5.0, "wall_s": 9.0, "eta_pf": 80.0, "falls": 1.0},  # a fall does not count
        {"steps": 10.0, "wall_s": 20.0, "eta_pf": 75.0, "falls": 0.0},
    ]
    assert first_at(curve, 70.5) == (10.0, 20.0)
    assert first_at(curve, 90.0) == (math.inf, math.inf)
    est = interval([1.0, 2.0, 3.0, 4.0, 100.0])
    assert est["median"] == 3.0 and est["worst"] == 1.0
    assert 2.0 <= est["iqm"] <= 4.0  # the interquartile mean ignores the outlier
    assert est["ci95"][0] <= est["iqm"] <= est["ci95"][1]


def test_resume_continues_the_runs_of_a_stopped_sweep(tmp_path: Path) -> None:
    """``--resume`` continues each existing run from its checkpoint to the new budget; the
    joined curve goes on in steps and wall time, and the first run's log is kept."""
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    root = tmp_path / "sweep"
    args = ["--configs", str(cfg), "--seeds", "0", "--out-dir", str(root), "--workers", "1"]
    assert main([*args, "--total-steps", "300"]) == 0
    first = read_curve(root / "tiny-s0")
    log = root / "tiny-s0" / "train.log"
    first_log = log.read_text()
    assert first[-1]["steps"] == 300
    assert main([*args, "--total-steps", "600", "--resume"]) == 0
    curve = read_curve(root / "tiny-s0")
    steps, walls = [r["steps"] for r in curve], [r["wall_s"] for r in curve]
    assert steps[-1] == 600 and steps == sorted(set(steps)), steps
    assert walls == sorted(walls) and walls[-1] > first[-1]["wall_s"], walls
    assert log.read_text().startswith(first_log) and "train: resuming" in log.read_text()
    doc = json.loads((root / "sweep.json").read_text())
    assert doc["runs"][0]["steps"] == 600


def test_a_resumed_curve_drops_the_lost_rows_and_counts_wall_time_on(tmp_path: Path) -> None:
    """Rows after the checkpoint a run was continued from are gone (their actors too); the
    continued rows' wall clock, which starts again from zero, counts on from the last kept."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "eval.csv").write_text(
        "steps,wall_s,eta_pf,falls\n"
        "0,1.0,-9.0,0\n5,100.0,10.0,0\n10,200.0,20.0,0\n15,300.0,30.0,0\n"
        "15,30.0,31.0,0\n20,130.0,40.0,0\n"  # continued from the checkpoint at 10
        "20,140.0,40.5,0\n"  # the final evaluation at the last periodic one's step
        "25,20.0,50.0,0\n"  # continued from the checkpoint at 20 (wall from zero again)
    )
    curve = read_curve(run)
    assert [r["steps"] for r in curve] == [0, 5, 10, 15, 20, 25]
    assert [r["wall_s"] for r in curve] == [1.0, 100.0, 200.0, 230.0, 340.0, 360.0]
    assert [r["eta_pf"] for r in curve[3:]] == [31.0, 40.5, 50.0]
