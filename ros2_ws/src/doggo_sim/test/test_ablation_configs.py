"""The paper's-reward config and the ablations of scratch.yaml: each changes what its name
says and nothing else, and the actor-initialisation switch does what it says."""

from __future__ import annotations

import pytest
import torch

from doggo_sim.learning.sac_model import mean_layer, new_model, training_env
from doggo_sim.learning.train_config import DEFAULT_CONFIG_PATH, load_config

CONFIG_DIR = DEFAULT_CONFIG_PATH.parent
SHAPING = ("tilt_weight", "action_rate_weight", "drift_weight", "swing_weight")
#: Each ablation file and the one (section, key, value) it changes from scratch.yaml.
ABLATIONS = {
    "ablation_no_tilt.yaml": ("env", "tilt_weight", 0.0),
    "ablation_no_action_rate.yaml": ("env", "action_rate_weight", 0.0),
    "ablation_no_drift.yaml": ("env", "drift_weight", 0.0),
    "ablation_no_swing.yaml": ("env", "swing_weight", 0.0),
    "ablation_gamma_099.yaml": ("sac", "gamma", 0.99),
    "ablation_sb3_actor_init.yaml": ("sac", "calm_init", False),
}


def _diff(a: dict, b: dict) -> dict[tuple[str, str], tuple]:
    """(section, key) -> (a's, b's) wherever two resolved configs differ."""
    out = {}
    for section in a.keys() | b.keys():
        sa, sb = a.get(section), b.get(section)
        if isinstance(sa, dict) and isinstance(sb, dict):
            out |= {(section, k): (sa.get(k), sb.get(k)) for k in sa.keys() | sb.keys()
                    if sa.get(k) != sb.get(k)}  # fmt: skip
        elif sa != sb:
            out[(section, "")] = (sa, sb)
    return out


@pytest.mark.parametrize("name", sorted(ABLATIONS))
def test_an_ablation_changes_one_setting(name: str) -> None:
    base = load_config(CONFIG_DIR / "scratch.yaml").as_dict()
    section, key, value = ABLATIONS[name]
    assert base[section][key] != value, "the setting ablated is on in scratch.yaml"
    assert _diff(base, load_config(CONFIG_DIR / name).as_dict()) == {
        (section, key): (base[section][key], value)
    }


def test_paper_eq2_is_eq2_alone() -> None:
    base = load_config(CONFIG_DIR / "scratch.yaml")
    cfg = load_config(CONFIG_DIR / "paper_eq2.yaml")
    assert cfg.env.reward_k == 0.01
    assert cfg.env.obs_noise == cfg.env.action_noise == 0.05
    diff = _diff(base.as_dict(), cfg.as_dict())
    assert set(diff) == {("env", k) for k in SHAPING}
    assert all(new == 0.0 for _, new in diff.values())
    for other in ("slip_weight", "ramp_slip_weight", "fall_penalty"):
        assert cfg.as_dict()["env"][other] == 0.0


def test_calm_init_switch(tmp_path) -> None:
    """calm_init: log std at initial_log_std and a small mean head; off: SB3's own start."""
    cfg = load_config(
        CONFIG_DIR / "scratch.yaml",
        {"sac": {"buffer_size": 100}, "env": {"episode_seconds": 1.0}},
    )
    env = training_env(cfg)
    torch.manual_seed(0)
    calm = new_model(cfg, env)
    torch.manual_seed(0)
    sb3 = new_model(cfg.with_overrides({"sac": {"calm_init": False}}), env)
    for model, log_std in ((calm, -2.0), (sb3, None)):
        bias = model.actor.log_std.bias
        if log_std is None:
            assert not torch.allclose(bias, torch.full_like(bias, -2.0))
        else:
            assert torch.equal(bias, torch.full_like(bias, log_std))
    w_calm, w_sb3 = mean_layer(calm)[0].weight, mean_layer(sb3)[0].weight
    assert torch.allclose(w_calm, 0.1 * w_sb3)
    assert not torch.equal(mean_layer(sb3)[0].bias, torch.zeros_like(mean_layer(sb3)[0].bias))
