"""Evaluation groups REF19 / LEVEL, the report folder and local vs Ray runs."""

from __future__ import annotations

import json
import math

import pytest

from doggo_sim.experiments import report
from doggo_sim.experiments.evaluate import GROUPS, RunSpec, add_eta_cg, main, run_specs


def test_every_group_runs_and_gives_finite_numbers(report_files):
    policy, model = report_files
    specs = [
        RunSpec(100.0, 90.0, g, 0, 2.0, policy=policy, ref19_model=model, record_series=True)
        for g in GROUPS
    ]
    results = run_specs(specs, workers=1, progress=False)
    add_eta_cg(results)
    assert [r.group for r in results] == list(GROUPS)
    bench = results[0].mean_bench_tilt_deg
    for r in results:
        assert math.isfinite(r.mean_tilt_deg) and r.mean_tilt_deg >= 0
        # Same seed: the same bench motion (the platform is dynamic, the robot nudges it).
        assert r.mean_bench_tilt_deg == pytest.approx(bench, rel=1e-3)
        assert len(r.series["robot"]) == 200
        if r.group not in ("PF", "CG"):
            assert math.isfinite(r.eta_pf) and math.isfinite(r.eta_cg)
    # The controllers do act: their trunks do not follow the held robot's.
    cg = results[1].mean_tilt_deg
    assert results[GROUPS.index("LEVEL")].mean_tilt_deg != pytest.approx(cg, rel=1e-3)
    assert results[GROUPS.index("REF19")].mean_tilt_deg != pytest.approx(cg, rel=1e-3)


def test_evaluate_cli_ramp_flags(report_files, tmp_path, capsys):
    policy, model = report_files
    out = tmp_path / "r.json"
    argv = ["--groups", "CG,LEVEL", "--duration-s", "1", "--workers", "1", "--no-progress"]
    argv += ["--disturbance", "ramp", "--ramp-rate", "5", "--json", str(out), "--series"]
    assert main(argv) == 0
    rows = json.loads(out.read_text())["results"]
    assert [r["group"] for r in rows] == ["CG", "LEVEL"]
    # The ramp bench reaches about 5 deg/s x 1 s.
    assert max(rows[0]["series"]["bench"]) == pytest.approx(5.0, abs=0.3)
    assert main(["--groups", "NOPE"]) == 2


def test_evaluate_cli_latency_steps(report_files, tmp_path):
    """--latency-steps delays what the controller sees: the same controller does worse."""
    out = tmp_path / "lat.json"
    base = ["--groups", "LEVEL", "--duration-s", "3", "--workers", "1", "--no-progress"]
    etas = []
    for k in ("0", "3"):
        assert main([*base, "--latency-steps", k, "--json", str(out)]) == 0
        etas.append(json.loads(out.read_text())["results"][0]["eta_pf"])
    assert etas[1] < etas[0] - 1.0
    assert main([*base, "--latency-steps", "8"]) == 2


def test_report_contains_every_table_and_figure(report_files, tmp_path):
    policy, model = report_files
    out = tmp_path / "rep"
    argv = ["--out-dir", str(out), "--duration-s", "1", "--quick", "--policy", policy]
    argv += ["--ref19-model", model, "--workers", "1", "--no-progress"]
    assert report.main(argv) == 0
    doc = json.loads((out / "report.json").read_text())
    assert doc["settings"]["seconds"] == 1.0 and doc["settings"]["quick"]
    for name in report.TABLE_FILES:
        for ext in ("csv", "json", "md"):
            assert (out / f"{name}.{ext}").stat().st_size > 0, name
    for name in report.FIGURE_FILES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    summary = (out / "summary.md").read_text()
    assert "## Verdict" in summary and "LEVEL" in summary and "REF19" in summary
    t1 = json.loads((out / "table1_mean_tilts.json").read_text())
    row = next(r for r in t1["rows"] if r[0] == 100.0)
    col = t1["columns"].index("eps90_PF_paper")
    assert row[col] == 5.25  # the paper's number beside ours
    assert row[t1["columns"].index("eps90_EG")] is not None
    assert set(doc["group_means"]) == set(GROUPS)
    assert len(json.loads((out / "runs.json").read_text())["results"]) == doc["settings"]["runs"]
    # Under each table that compares controllers: the best one by that table's numbers.
    tables = ("table1_mean_tilts", "table2L_eta_LEVEL", "table4_real", "table5_random", "boundary")
    for name in tables:
        assert "\nbest" in (out / f"{name}.md").read_text(), name
    assert summary.count("\nbest") == 7
    # Without --compare-engine: no sim-to-sim runs, table or keys.
    assert not list(out.glob(f"{report.SIM_TO_SIM_FILE}.*"))
    assert "sim_to_sim" not in doc and "compare_sim" not in doc
    assert "compare_engine" not in doc["settings"]
    assert {s["engine"] for s in json.loads((out / "runs.json").read_text())["specs"]} == {
        "pybullet"
    }
    ramps = json.loads((out / "boundary.json").read_text())
    assert "bench_tilt_at_robot_2deg" in ramps["columns"]
    assert report.main([*argv, "--latency-steps", "8"]) == 2


def test_best_line_names_the_best_mean_and_counts_its_wins():
    from doggo_sim.experiments.report.verdicts import best_line

    etas = {"EG": [80.0, 90.0, None], "LEVEL": [85.0, 88.0, 95.0], "REF19": [40.0, 50.0, 60.0]}
    assert best_line(etas, "η_PF", True, "conditions") == (
        "best (highest η_PF of EG, LEVEL, REF19): LEVEL (mean η_PF 89.3 %) at 2 of 3 conditions"
    )
    tilts = {"CG": [5.0, 6.0], "EG": [1.0, 2.5]}
    assert best_line(tilts, "θz", False, "runs", " in the sim") == (
        "best in the sim (lowest θz of CG, EG): EG (mean θz 1.75°) at 2 of 2 runs"
    )
    assert best_line({"EG": [None]}, "θz", False, "runs").endswith(": - (no numbers)")


def test_ramp_best_line_ranks_by_fall_then_by_the_tilt_limit():
    from doggo_sim.experiments.report.verdicts import (
        bench_tilt_when_robot_exceeds,
        ramp_best_line,
    )

    series = {"robot": [0.5, 1.9, 2.1, 3.0], "bench": [5.0, 10.0, 15.0, 20.0]}
    assert bench_tilt_when_robot_exceeds(series, 2.0) == 15.0
    assert bench_tilt_when_robot_exceeds(series, 5.0) is None
    assert bench_tilt_when_robot_exceeds(None, 2.0) is None

    def row(rate, group, fell, at, tilt_at):
        return {"ramp_rate_deg_s": rate, "group": group, "fell": fell,
                "bench_tilt_at_fall_deg": at, "bench_tilt_at_robot_2deg": tilt_at}  # fmt: skip

    boundary = [
        row(1.0, "EG", False, None, 22.0),  # no fall: beats LEVEL's fall at 30 deg
        row(1.0, "LEVEL", True, 30.0, 25.0),
        row(5.0, "EG", False, None, 12.0),
        row(5.0, "LEVEL", False, None, None),  # never past 2 deg: beats EG at 12 deg
    ]
    line = ramp_best_line(boundary)
    assert line.endswith(": EG at 1 of 2 ramps") or line.endswith(": LEVEL at 1 of 2 ramps")
    boundary[3] = row(5.0, "LEVEL", False, None, 10.0)
    assert ramp_best_line(boundary).endswith(": EG at 2 of 2 ramps")


def test_report_runs_as_a_module_with_the_shared_flags():
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "doggo_sim.experiments.report", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for flag in ("--out-dir", "--duration-s", "--seed", "--latency-steps", "--ray-address"):
        assert flag in out
    assert "--seconds" not in out


def test_rig_table4_takes_named_conditions_only():
    from doggo_sim.experiments.rig_table4 import named_conditions

    assert named_conditions("real") == named_conditions("real10,REAL20") == ["real10", "real20"]
    with pytest.raises(ValueError, match="named conditions only"):
        named_conditions("real10,100:90")


def test_local_and_ray_runs_agree(report_files):
    pytest.importorskip("ray")
    policy, model = report_files
    specs = [
        RunSpec(100.0, 90.0, "LEVEL", 3, 1.0),
        RunSpec(50.0, 45.0, "REF19", 4, 1.0, ref19_model=model),
    ]
    local = run_specs(specs, workers=1, progress=False)
    on_ray = run_specs(specs, workers=2, progress=False, ray_address="local")
    assert on_ray == local


def test_plan_delays_every_run_and_table4_runs_the_named_conditions():
    from doggo_sim.experiments.conditions import NAMED_CONDITIONS
    from doggo_sim.experiments.report import TABLE4_GROUPS, plan

    exps = plan(5.0, 0, None, quick=True, latency_steps=2)
    assert all(s.latency_steps == 2 for runs in exps.values() for s in runs)
    real = exps["real"]
    assert {(s.condition, s.group) for s in real} == {
        (n, g) for n in NAMED_CONDITIONS for g in TABLE4_GROUPS
    }
    assert all(s.amplitude_m == NAMED_CONDITIONS[s.condition].amplitude_m for s in real)
