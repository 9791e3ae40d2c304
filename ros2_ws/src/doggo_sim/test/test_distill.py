"""The steep-ramp distillation stage: its labelling rule, its settings, and one short run."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
import torch

from doggo_policy import contract
from doggo_policy.policy_file import (
    DeterministicActor,
    bundled_policy_path,
    load_policy,
    read_metadata,
    save_policy,
)
from doggo_sim.learning import distill
from doggo_sim.learning.distill import (
    DistillSettings,
    collect_episode,
    labels,
    load_actor,
)

N_OBS = contract.OBSERVATION_SIZE


def _row(level: list[float], bench_deg: float, ramp: bool) -> np.ndarray:
    obs = np.zeros(N_OBS)
    obs[contract.OBS_QUATERNION] = (0.0, 0.0, 0.0, 1.0)
    return np.r_[obs, level, bench_deg, float(ramp)].astype(np.float32)


def test_labels_follow_level_only_on_steep_ramps_and_push_its_saturated_joints_to_the_bound():
    s = DistillSettings()
    anchor = load_actor(str(bundled_policy_path()))
    level = [0.97, -0.96, 0.5, -0.2, 0.0, 0.94, -1.0, 1.0]
    rows = torch.as_tensor(
        np.stack(
            [
                _row(level, 35.0, True),  # steep ramp: LEVEL's label
                _row(level, 25.0, True),  # ramp below steep_deg: the file's own
                _row(level, 35.0, False),  # not a ramp: the file's own
            ]
        )
    )
    got = labels(anchor, rows, s)
    b = math.atanh(s.bound)
    want = [b, -b, math.atanh(0.5), math.atanh(-0.2), 0.0, math.atanh(0.94), -b, b]
    np.testing.assert_allclose(got[0].numpy(), want, rtol=1e-4)  # float32 atanh
    own = torch.clamp(anchor.gaussian_mean(rows[1:, :N_OBS]), -s.anchor_clip, s.anchor_clip)
    np.testing.assert_allclose(got[1:].detach().numpy(), own.detach().numpy(), rtol=1e-6)


@pytest.mark.parametrize(
    "bad",
    [
        {"rounds": 0},
        {"updates": 0},
        {"ramp_episodes": -1},
        {"saturated": 1.0},
        {"bound": 1.0},
        {"anchor_clip": 0.0},
        {"latency_steps": (2, 1)},
        {"latency_steps": (0, 8)},
        {"delta_deg_s": (100.0, 50.0)},
        {"epsilon_deg": (0.0, 90.0)},
        {"random_episodes": -1},
    ],
)
def test_settings_out_of_range_are_refused(bad):
    with pytest.raises(ValueError):
        DistillSettings(**bad)


def test_a_short_stage_moves_the_steep_states_to_their_labels_and_keeps_the_rest(tmp_path):
    """One round on one fast ramp (15 deg/s for 3 s: past 30 deg from 2 s on) and one second
    of a sine condition, through the installed entry point's argument parser."""
    source, out = str(bundled_policy_path()), tmp_path / "distilled.pt"
    flags = {"rounds": 1, "ramp_episodes": 1, "sine_episodes": 1, "updates": 300,
             "learning_rate": 1e-3, "ramp_seconds": 3.0, "sine_seconds": 1.0}  # fmt: skip
    argv = ["--policy", source, "--output", str(out), "--workers", "1"]
    for k, v in flags.items():
        argv += ["--" + k.replace("_", "-"), str(v)]
    distill.main([*argv, "--ramp-rate-deg-s", "15", "15"])
    s = DistillSettings(**flags, ramp_rate_deg_s=(15.0, 15.0))

    load_policy(out)  # a valid policy file: the contract checks pass
    record = read_metadata(out)["provenance"]["distilled"]
    assert record["source"] == bundled_policy_path().name
    assert record["source_sha256"] == hashlib.sha256(bundled_policy_path().read_bytes()).hexdigest()
    source_stages = read_metadata(source)["provenance"]["stages"]  # the bundled file's
    stages = read_metadata(out)["provenance"]["stages"]
    assert stages == [*source_stages, {"stage": len(source_stages) + 1, "tool": "distill"}]
    assert record["settings"]["updates"] == 300 and len(record["losses"]) == 1

    table = torch.as_tensor(collect_episode(source, "ramp", 0, s))  # round 0's ramp episode
    before, after = load_actor(source), load_actor(str(out))
    target = labels(before, table, s)
    steep = (table[:, -1] > 0.5) & (table[:, -2] >= s.steep_deg)
    assert 50 < int(steep.sum()) < len(table)
    with torch.no_grad():
        err = [
            torch.mean((a.gaussian_mean(table[:, :N_OBS]) - target) ** 2, dim=1)
            for a in (before, after)
        ]
        moved = (
            torch.tanh(after.gaussian_mean(table[:, :N_OBS]))
            - torch.tanh(before.gaussian_mean(table[:, :N_OBS]))
        ).abs()
    assert err[1][steep].mean() < 0.5 * err[0][steep].mean()
    assert moved[~steep].mean() < 0.02  # the rest within 1 % of the command range, on average


def test_an_actor_with_a_clipped_mean_is_refused(tmp_path):
    path = tmp_path / "clipped.pt"
    save_policy(DeterministicActor(mean_clip=2.0), path)
    with pytest.raises(ValueError, match="mean clip"):
        load_actor(str(path))
