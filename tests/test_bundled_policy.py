"""The bundled policy file meets the project's bar: better than the paper in all 18 conditions,
the figures on record, and better than LEVEL under the rig's delay.

Issue 4's acceptance: at delta = 100 deg/s, epsilon = 90 deg eta_PF >= 75 % and eta_CG >= 80 %
(paper 70.54 / 78.53 %), and no fall in any condition of Table 1. The mission asks for better
balance than the paper in every condition, so eta_PF and eta_CG are checked against the
paper's Table 2 at each of the 18 (30 s runs, the paper's 5 % noise).  Those checks, LEVEL at two
periods of delay, the holds and the ramps run on evaluation seeds reserved for acceptance
(``acceptance.HELD_OUT_SEEDS``: no screen or choice used them), so a file chosen on seed 0 does
not pass on seed 0's luck.  The seed-0 runs must give the figures recorded when the file was
bundled (``tests/data/bundled_policy_record.json``, which names the file by its SHA-256) within
1.5 pp.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from doggo_policy.policy_file import bundled_policy_path, load_policy
from doggo_sim.experiments.acceptance import HELD_OUT_SEEDS, RAMP_FALL_SLACK_DEG
from doggo_sim.experiments.evaluate import PAPER_CONDITIONS, evaluate
from doggo_sim.experiments.report import PAPER_ETA

RECORD = Path(__file__).resolve().parent / "data" / "bundled_policy_record.json"
TOLERANCE_PP = 1.5
HELD_OUT = HELD_OUT_SEEDS[0]  #: the seed of the single-seed checks


def _eg_rows(seed: int) -> dict:
    path = bundled_policy_path()
    load_policy(path)  # the file matches the contract (raises otherwise)
    rows = evaluate(list(PAPER_CONDITIONS), ["CG", "EG"], seconds=30.0, seed=seed, progress=False)
    return {(r.delta_deg_s, r.epsilon_deg): r for r in rows if r.group == "EG"}


@pytest.fixture(scope="module")
def results():
    """The 18 conditions on a held-out seed."""
    return _eg_rows(HELD_OUT)


@pytest.fixture(scope="module")
def recorded_seed_results():
    """The 18 conditions on the record's seed (0)."""
    return _eg_rows(json.loads(RECORD.read_text())["results"][0]["seed"])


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


def test_figures_are_the_ones_on_record(recorded_seed_results):
    results = recorded_seed_results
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
    """Mean margin over two held-out seeds (the file: +7 to +9 pp at these three)."""
    margins = []
    for seed in HELD_OUT_SEEDS[:2]:
        rows = evaluate([condition], ["EG", "LEVEL"], seconds=30.0, seed=seed, progress=False,
                        latency_steps=2)  # fmt: skip
        eg, level = (next(r for r in rows if r.group == g) for g in ("EG", "LEVEL"))
        assert not eg.fell, f"falls at seed {seed}"
        margins.append(eg.eta_pf - level.eta_pf)
    assert sum(margins) / len(margins) >= 0.0, margins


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
        ep = run_episode(env, torch_controller(policy.module), seed=HELD_OUT)
    finally:
        env.close()
    assert not ep.terminated, f"fell or left the platform after {ep.time_s:.1f} s"
    assert ep.time_s == pytest.approx(120.0)
    assert ep.tilts.eta_percent >= 80.0, ep.tilts.eta_percent
    moved = ep.stance_moved_m
    assert moved < 0.05, f"the robot walked {moved * 100:.1f} cm on the platform in 120 s"


@pytest.mark.parametrize("rate", [1.0, 5.0])
def test_holds_on_the_ramps_as_long_as_level(rate):
    """The ramps of Figs. 11-12 on three held-out seeds.  Both controllers end where the feet
    slide away (LEVEL at 40.95-41.02 / 42.73 deg of bench tilt), so a fall is judged only as
    "no earlier than LEVEL": no seed more than 0.1 deg before it (the file: -0.00 to +0.01 deg;
    stage 5's file falls 0.24-0.34 deg before LEVEL at these seeds, and fails here).  The
    trunk stays within 2 deg to 20 deg of bench tilt at the median seed (the file: 21.3 / 21.4
    deg; LEVEL 22.8 / 22.9 deg)."""
    import statistics

    from doggo_sim.experiments.evaluate import run_specs
    from doggo_sim.experiments.report.plan import plan
    from doggo_sim.experiments.report.verdicts import bench_tilt_when_robot_exceeds

    gaps, past_2deg = [], []
    for seed in HELD_OUT_SEEDS[:3]:
        ramps = {(s.group, s.ramp_rate_deg_s): s for s in plan(30.0, seed, None, False)["ramp"]}
        eg, level = run_specs([ramps[(g, rate)] for g in ("EG", "LEVEL")], workers=2,
                              progress=False)  # fmt: skip
        assert level.fell, "LEVEL no longer falls off the ramp: the check needs a new reference"
        eg_at = eg.bench_tilt_at_fall_deg if eg.fell else 90.0
        gaps.append(eg_at - level.bench_tilt_at_fall_deg)
        past = bench_tilt_when_robot_exceeds(eg.series, 2.0)
        past_2deg.append(90.0 if past is None else past)
    assert min(gaps) >= -RAMP_FALL_SLACK_DEG, gaps
    assert statistics.median(past_2deg) >= 20.0, past_2deg
