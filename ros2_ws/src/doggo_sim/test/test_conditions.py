"""Named conditions real10 / real20 and the sim calibrated to the paper's real robot (Table 4)."""

from __future__ import annotations

import json

import pytest

from doggo_sim.experiments.conditions import NAMED_CONDITIONS, Condition, parse_conditions
from doggo_sim.experiments.evaluate import evaluate, main, results_json
from doggo_sim.experiments.paper_data import PAPER_TABLE4


def test_parse_named_and_numeric_conditions():
    conds = parse_conditions("100:90, real10,REAL20")
    assert conds[0] == Condition(100.0, 90.0)
    assert conds[1] is NAMED_CONDITIONS["real10"] and conds[2] is NAMED_CONDITIONS["real20"]
    d, e = conds[1]
    assert (d, e) == (36.0, conds[1].epsilon_deg)  # a motor period of 10 s
    assert parse_conditions("real") == list(NAMED_CONDITIONS.values())
    assert len(parse_conditions("paper")) == 18
    with pytest.raises(ValueError, match="real10"):
        parse_conditions("real30")


def test_named_condition_rows_carry_their_name_and_the_sim(tmp_path):
    out = tmp_path / "r.json"
    assert main(["--conditions", "real10,100:90", "--groups", "PF", "--duration-s", "1",
                 "--no-progress", "--json", str(out)]) == 0  # fmt: skip
    doc = json.loads(out.read_text())
    named, plain = doc["results"]
    assert named["condition"] == "real10" and named["delta_deg_s"] == 36.0
    assert named["amplitude_m"] == NAMED_CONDITIONS["real10"].amplitude_m
    assert "condition" not in plain
    act = doc["sim"]["actuator"]
    assert set(act["odrive"]) >= {"pos_gain", "vel_gain", "vel_integrator_gain", "current_limit_a"}
    for key in ("link_stiffness_nm_per_rad", "link_damping_nm_s_per_rad", "gear_ratio"):
        assert act[key] > 0
    assert doc["sim"]["physics_rate_hz"] == 200.0 and doc["sim"]["bench_amplitude_m"] > 0


@pytest.fixture(scope="module")
def real_runs():
    """PF and CG over one motor period of each named condition."""
    out = {}
    for name, cond in NAMED_CONDITIONS.items():
        rows = evaluate([cond], ["PF", "CG"], seconds=360.0 / cond.delta_deg_s, progress=False)
        out[name] = {r.group: r for r in rows}
    return out


@pytest.mark.parametrize("name", sorted(NAMED_CONDITIONS))
def test_named_bench_reproduces_the_papers_pf_row(real_runs, name):
    pf, paper = real_runs[name]["PF"], PAPER_TABLE4[name]["PF"]
    assert pf.mean_tilt_deg == pytest.approx(paper.mean_deg, abs=0.1)
    assert pf.min_tilt_deg == pytest.approx(paper.min_deg, abs=0.05)


@pytest.mark.parametrize("name,ratio", [("real10", 1.13), ("real20", 1.10)])
def test_held_robot_tilts_more_than_the_bench_as_the_real_one(real_runs, name, ratio):
    """Table 4's CG / PF of the real robot: 5.12 / 4.54 and 5.45 / 4.94, within 0.03."""
    runs = real_runs[name]
    assert runs["CG"].mean_tilt_deg / runs["PF"].mean_tilt_deg == pytest.approx(ratio, abs=0.03)


def test_results_json_keeps_plain_rows_unchanged():
    rows = evaluate([(100.0, 90.0)], ["PF"], seconds=0.5, progress=False)
    doc = results_json(rows)
    assert set(doc) == {"sim", "results"}
    assert "amplitude_m" not in doc["results"][0]
