"""The bundled policy file meets the project's bar: better than the paper in all 18 conditions,
the figures on record, and better than LEVEL under the rig's delay.

Issue 4's acceptance: at delta = 100 deg/s, epsilon = 90 deg eta_PF >= 75 % and eta_CG >= 80 %
(paper 70.54 / 78.53 %), and no fall in any condition of Table 1. The mission asks for better
balance than the paper in every condition, so eta_PF and eta_CG are checked against the
paper's Table 2 at each of the 18 (30 s runs, seed 0, the paper's 5 % noise, as in docs/training.md).
The same runs must give the figures recorded when the file was bundled
(``tests/data/bundled_policy_record.json``, which names the file by its SHA-256) within 1.5 pp,
and EG must beat LEVEL (its gains tuned for that delay) at two control periods of delay, so a
file that only reproduces a model-based controller fails.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from doggo_policy.policy_file import bundled_policy_path, load_policy
from doggo_sim.experiments.evaluate import PAPER_CONDITIONS, evaluate
from doggo_sim.experiments.report import PAPER_ETA

RECORD = Path(__file__).resolve().parent / "data" / "bundled_policy_record.json"
TOLERANCE_PP = 1.5


@pytest.fixture(scope="module")
def results():
    path = bundled_policy_path()
    load_policy(path)  # the file matches the contract (raises otherwise)
    rows = evaluate(list(PAPER_CONDITIONS), ["CG", "EG"], seconds=30.0, seed=0, progress=False)
    return {(r.delta_deg_s, r.epsilon_deg): r for r in rows if r.group == "EG"}


def test_training_condition_beats_the_issue_bar(results):
    r = results[(100.0, 90.0)]
    assert not r.fell
    assert r.eta_pf >= 75.0 and r.eta_cg >= 80.0, (r.eta_pf, r.eta_cg)


def test_no_fall_and_better_than_the_paper_in_every_condition(results):
    assert len(results) == 18
    worse = []
    for (d, e), r in results.items():
        assert not r.fell, f"falls at {d:.0f}/{e:.0f}"
        paper_pf, paper_cg = PAPER_ETA["EG"][(int(d), int(e))]
        if not (r.eta_pf > paper_pf and r.eta_cg > paper_cg):
            worse.append((d, e, r.eta_pf, paper_pf, r.eta_cg, paper_cg))
    assert not worse, worse


def test_figures_are_the_ones_on_record(results):
    record = json.loads(RECORD.read_text())
    digest = hashlib.sha256(bundled_policy_path().read_bytes()).hexdigest()
    assert record["policy_sha256"] == digest, "a new bundled file needs a new record"
    off = []
    for row in record["results"]:
        if row["group"] != "EG":
            continue
        now = results[(row["delta_deg_s"], row["epsilon_deg"])]
        for key in ("eta_pf", "eta_cg"):
            if abs(getattr(now, key) - row[key]) > TOLERANCE_PP:
                off.append(
                    (row["delta_deg_s"], row["epsilon_deg"], key, getattr(now, key), row[key])
                )
    assert not off, off


@pytest.mark.parametrize("condition", [(100.0, 90.0), (50.0, 120.0), (200.0, 45.0)])
def test_beats_level_with_two_periods_of_delay(condition):
    rows = evaluate([condition], ["EG", "LEVEL"], seconds=30.0, seed=0, progress=False,
                    latency_steps=2)  # fmt: skip
    eg, level = (next(r for r in rows if r.group == g) for g in ("EG", "LEVEL"))
    assert not eg.fell and eg.eta_pf >= level.eta_pf, (eg.eta_pf, level.eta_pf)


@pytest.mark.parametrize("delta", [100.0, 200.0])
def test_stays_level_and_on_the_spot_for_two_minutes(delta):
    """Long runs: a policy that shuffles its feet walks off the bench after a minute or two,
    which the 30 s table cannot see (a candidate with 88 % there fell after 116 s)."""
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.learning.env_config import DisturbanceConfig, EpisodeConfig
    from doggo_sim.learning.rollout import run_episode, torch_controller

    policy = load_policy(bundled_policy_path())
    env = DoggoBalanceEnv(
        DisturbanceConfig(delta_deg_s=delta, epsilon_deg=90.0),
        episode=EpisodeConfig(seconds=120.0),
    )
    try:
        ep = run_episode(env, torch_controller(policy.module), seed=0)
    finally:
        env.close()
    assert not ep.terminated, f"fell or left the platform after {ep.time_s:.1f} s"
    assert ep.time_s == pytest.approx(120.0)
    assert ep.tilts.eta_percent >= 80.0, ep.tilts.eta_percent
    moved = ep.stance_moved_m
    assert moved < 0.05, f"the robot walked {moved * 100:.1f} cm on the platform in 120 s"


@pytest.mark.parametrize(("rate", "margin_deg"), [(1.0, 0.5), (5.0, 0.05)])
def test_holds_on_the_ramps_about_as_long_as_level(rate, margin_deg):
    """The ramps of Figs. 11-12: both controllers end where the feet slide away (LEVEL at
    40.9 / 42.7 deg of bench tilt); a file that tips itself over earlier, as an earlier file
    did at 35.6 / 38.9 deg, fails.  The margins are 0.5 deg at 1 deg/s (the file: 0.36 deg
    before LEVEL) and 0.05 deg at 5 deg/s (the file: level with it)."""
    from doggo_sim.experiments.evaluate import run_specs
    from doggo_sim.experiments.report.plan import plan
    from doggo_sim.experiments.report.verdicts import bench_tilt_when_robot_exceeds

    ramps = {(s.group, s.ramp_rate_deg_s): s for s in plan(30.0, 0, None, False)["ramp"]}
    specs = [ramps[(g, rate)] for g in ("EG", "LEVEL")]
    eg, level = run_specs(specs, workers=1, progress=False)
    assert level.fell, "LEVEL no longer falls off the ramp: the check needs a new reference"
    eg_at = eg.bench_tilt_at_fall_deg if eg.fell else 90.0
    assert eg_at >= level.bench_tilt_at_fall_deg - margin_deg, (eg_at, level.bench_tilt_at_fall_deg)
    # Issue 15's bar: the tilt stays within 2 deg to 20 deg of bench tilt (the file: 21.2 /
    # 20.8 deg; the file of contract 1.0.0, phi 0.35 rad: 14.7-15.0 deg).
    past_2deg = bench_tilt_when_robot_exceeds(eg.series, 2.0)
    assert past_2deg is None or past_2deg >= 20.0, past_2deg
