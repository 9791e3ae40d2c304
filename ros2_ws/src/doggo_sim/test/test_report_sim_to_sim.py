"""``report --compare-engine``: the sim-to-sim table (EG and LEVEL on both engines) and its
function on hand-made rows."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import pytest

from doggo_sim.experiments import report
from doggo_sim.experiments.report.plan import compare_runs, plan
from doggo_sim.experiments.report.sim_to_sim import (
    compare,
    keyed,
    markdown,
    ordered,
    sim_to_sim_table,
    summary_line,
)
from doggo_sim.experiments.runner import RunResult


def _main_table_eta(out, label: str, group: str) -> float:
    """The report's own number for a condition: Table 2 / 2L (sine) or Table 4 (named)."""
    if label.startswith("real"):
        t4 = json.loads((out / "table4_real.json").read_text())
        cols = t4["columns"]
        (row,) = [r for r in t4["rows"] if (r[0], r[1]) == (label, group)]
        return row[cols.index("eta_PF")]
    name = {"EG": "table2_eta_EG", "LEVEL": "table2L_eta_LEVEL"}[group]
    t = json.loads((out / f"{name}.json").read_text())
    d, e = (float(x) for x in label.split("/"))
    (row,) = [r for r in t["rows"] if r[0] == d]
    return row[t["columns"].index(f"eps{e:g}_eta_PF")]


def test_quick_report_compares_eg_and_level_on_mujoco(report_files, tmp_path):
    policy, model = report_files
    out = tmp_path / "rep"
    argv = ["--out-dir", str(out), "--duration-s", "1", "--quick", "--policy", policy]
    argv += ["--ref19-model", model, "--workers", "1", "--no-progress"]
    assert report.main([*argv, "--compare-engine", "mujoco"]) == 0
    name = report.SIM_TO_SIM_FILE
    for ext in ("csv", "json", "md"):
        assert (out / f"{name}.{ext}").stat().st_size > 0, ext
    table = json.loads((out / f"{name}.json").read_text())
    cols, rows = table["columns"], table["rows"]
    with (out / f"{name}.csv").open() as f:
        assert next(csv.reader(f)) == cols
    assert [r[0] for r in rows] == ["100/90", "50/45", "real10", "real20"]
    for g in ("EG", "LEVEL"):
        pb, mj = cols.index(f"{g}_eta_PF_pybullet"), cols.index(f"{g}_eta_PF_mujoco")
        gap = cols.index(f"{g}_gap_pp")
        for r in rows:
            assert r[pb] == _main_table_eta(out, r[0], g), (g, r[0])  # the same runs' numbers
            assert isinstance(r[mj], float)
            assert r[gap] == r[mj] - r[pb]
    runs = json.loads((out / "runs.json").read_text())
    twins = [(s, res) for s, res in zip(runs["specs"], runs["results"], strict=True)
             if s["engine"] == "mujoco"]  # fmt: skip
    assert len(twins) == 8 and {s["group"] for s, _ in twins} == {"EG", "LEVEL"}
    assert {s["seconds"] for s, _ in twins} == {1.0}
    for e in ("pybullet", "mujoco"):
        fell = sum(res["fell"] for s, res in zip(runs["specs"], runs["results"], strict=True)
                   if s["engine"] == e and s["group"] in ("EG", "LEVEL")
                   and s["disturbance"] == "sine" and s["trunk_mass_kg"] is None
                   and s["velocity_scale"] == s["torque_scale"] == 1.0)  # fmt: skip
        assert sum(r[cols.index(f"falls_{e}")] for r in rows) == fell, e
    md = (out / f"{name}.md").read_text()
    assert "EG PyBullet | EG MuJoCo | gap (pp)" in md and "falls MuJoCo" in md
    assert "Worst |gap|: EG" in md
    doc = json.loads((out / "report.json").read_text())
    assert doc["settings"]["compare_engine"] == "mujoco"
    assert doc["compare_sim"]["engine"] == "mujoco" and runs["compare_sim"] == doc["compare_sim"]
    s2s = doc["sim_to_sim"]
    assert s2s["summary"]["engines"] == ["pybullet", "mujoco"]
    assert s2s["summary"]["conditions"] == 4
    summary = (out / "summary.md").read_text()
    assert "**Sim-to-sim.**" in summary and summary_line(s2s["summary"]) in summary


def test_compare_engine_is_checked(report_files, tmp_path, capsys):
    policy, _ = report_files
    base = ["--out-dir", str(tmp_path / "rep"), "--quick", "--policy", policy]
    for argv in (["--compare-engine", "pybullet"], ["--engine", "mujoco", "--compare-engine",
                                                   "mujoco"]):  # fmt: skip
        with pytest.raises(SystemExit) as exit_:
            report.main([*base, *argv])
        assert exit_.value.code == 2
        assert "report: error: --compare-engine" in capsys.readouterr().err
    assert report.main([*base, "--compare-engine", "ode"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("report: error: --compare-engine: unknown engine 'ode'"), err
    assert not (tmp_path / "rep").exists()  # refused before any run


def test_compare_runs_are_the_eg_and_level_runs_of_tables_1_to_4_on_the_other_engine():
    exps = plan(7.0, 3, "p.pt", quick=False, latency_steps=2)
    twins = compare_runs(exps, "mujoco")
    main = [s for n in ("table", "real") for s in exps[n] if s.group in ("EG", "LEVEL")]
    assert len(twins) == 2 * (18 + 2)
    assert twins == [replace(s, engine="mujoco", record_series=False) for s in main]
    assert "compare" not in exps


def _row(cond: str, group: str, eta: float | None, fell: bool = False) -> dict:
    d, e = (36.0, 176.84) if cond.startswith("real") else map(float, cond.split("/"))
    named = {"condition": cond} if cond.startswith("real") else {}
    return {"delta_deg_s": d, "epsilon_deg": e, "group": group, "eta_pf": eta, "fell": fell,
            **named}  # fmt: skip


def test_compare_counts_falls_picks_the_worst_gap_and_counts_wins():
    pb = keyed([
        _row("100/90", "EG", 90.0), _row("100/90", "LEVEL", 80.0), _row("100/90", "PF", 0.0),
        _row("50/45", "EG", 70.0), _row("50/45", "LEVEL", 75.0, fell=True),
        _row("real10", "EG", 60.0), _row("real10", "LEVEL", 60.0),
    ])  # fmt: skip
    mj = keyed([
        _row("real10", "EG", 61.0), _row("real10", "LEVEL", None),
        _row("50/45", "EG", 71.0, fell=True), _row("50/45", "LEVEL", 65.0, fell=True),
        _row("100/90", "EG", 89.5), _row("100/90", "LEVEL", 92.0),
    ])  # fmt: skip
    rows, s = compare(pb, mj, ("pybullet", "mujoco"))
    assert [r["condition"] for r in rows] == ["100/90", "50/45", "real10"]  # first's order
    assert [r["EG_gap_pp"] for r in rows] == [-0.5, 1.0, 1.0]
    assert [r["LEVEL_gap_pp"] for r in rows] == [12.0, -10.0, None]  # a missing eta: no gap
    assert [(r["falls_pybullet"], r["falls_mujoco"]) for r in rows] == [(0, 0), (1, 2), (0, 0)]
    assert s["falls"] == 3 and s["falls_by_engine"] == {"pybullet": 1, "mujoco": 2}
    assert s["worst_abs_gap_pp"] == {"EG": 1.0, "LEVEL": 12.0}
    assert s["mean_gap_pp"]["EG"] == pytest.approx(0.5)
    assert s["mean_gap_pp"]["LEVEL"] == pytest.approx(1.0)
    # EG > LEVEL strictly: a tie (real10 on PyBullet) and a missing eta are no win.
    assert s["eg_wins"] == {"pybullet": 1, "mujoco": 1}
    lines = markdown(rows, s)
    assert lines[0] == (
        "| condition | EG PyBullet | EG MuJoCo | gap (pp) | LEVEL PyBullet | LEVEL MuJoCo "
        "| gap (pp) | falls PyBullet | falls MuJoCo |"
    )
    assert (
        lines[3]
        == "| 50/45 | 70.0 | 71.0 (fell) | +1.0 | 75.0 (fell) | 65.0 (fell) | -10.0 | 1 | 2 |"
    )
    assert lines[4] == "| real10 | 60.0 | 61.0 | +1.0 | 60.0 | - | - | 0 | 0 |"
    assert lines[-1] == (
        "Worst |gap|: EG 1.0 pp, LEVEL 12.0 pp; mean gap EG +0.5 pp; falls 3; EG beats LEVEL "
        "at 1/3 conditions on PyBullet, 1/3 on MuJoCo."
    )
    with pytest.raises(KeyError):
        compare(pb, keyed([_row("100/90", "EG", 1.0)]), ("pybullet", "mujoco"))


def _result(d: float, e: float, group: str, eta: float, fell: bool = False) -> RunResult:
    return RunResult(d, e, group, 0, 1.0, 1.0, 2.0, eta, None, fell)


def test_table_of_a_mujoco_report_keeps_pybullet_first(tmp_path):
    """--engine mujoco --compare-engine pybullet: the same columns, gap MuJoCo - PyBullet."""
    mj = [_result(100.0, 90.0, "EG", 91.0), _result(100.0, 90.0, "LEVEL", 85.0, fell=True)]
    mj.append(_result(100.0, 90.0, "CG", 0.0))
    pb = [_result(100.0, 90.0, "EG", 93.0), _result(100.0, 90.0, "LEVEL", 80.0)]
    text, data = sim_to_sim_table(tmp_path, mj, pb, ("mujoco", "pybullet"), 2)
    assert ordered("mujoco", "pybullet") == ("pybullet", "mujoco")
    table = json.loads((tmp_path / "sim_to_sim.json").read_text())
    row = dict(zip(table["columns"], table["rows"][0], strict=True))
    assert row["EG_eta_PF_pybullet"] == 93.0 and row["EG_eta_PF_mujoco"] == 91.0
    assert row["EG_gap_pp"] == -2.0 and row["LEVEL_gap_pp"] == 5.0
    assert (row["falls_pybullet"], row["falls_mujoco"]) == (0, 1)
    assert "delay 2 control periods; gap = MuJoCo − PyBullet" in text
    assert data["summary"]["worst_abs_gap_pp"] == {"EG": 2.0, "LEVEL": 5.0}
    assert (tmp_path / "sim_to_sim.md").read_text() == text + "\n"
