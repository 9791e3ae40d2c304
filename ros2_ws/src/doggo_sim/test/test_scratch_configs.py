"""The from-scratch training configs: the paper's method (no demonstrations, no cloning), the
automatic curriculum, and a short run of each through the ``train`` entry point."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from doggo_sim.learning.train import main
from doggo_sim.learning.train_config import DEFAULT_CONFIG_PATH, load_config

CONFIG_DIR = DEFAULT_CONFIG_PATH.parent
SCRATCH = ("scratch.yaml", "scratch_rig.yaml")


@pytest.mark.parametrize("name", SCRATCH)
def test_scratch_config_is_the_papers_method(name: str) -> None:
    cfg = load_config(CONFIG_DIR / name)
    assert cfg.demonstrations.controller is None  # no teacher, no cloned actor
    assert cfg.demonstrations.bc_weight == 0.0
    assert cfg.sac.actor_lr_scale == 1.0  # plain SAC: the actor learns at the critic's rate
    assert tuple(cfg.sac.net_arch) == (256, 256)
    assert cfg.env.obs_noise == cfg.env.action_noise == 0.05  # the paper's 5 %
    # Automatic: promotes on success, demotes on a fall, from the bottom.
    assert cfg.env.curriculum and cfg.curriculum.start_level == 0.0
    assert cfg.curriculum.promote_eta > 0.0 and cfg.curriculum.step_down > 0.0


def test_scratch_rig_adds_the_rigs_randomisation_only() -> None:
    plain = load_config(CONFIG_DIR / "scratch.yaml")
    rig = load_config(CONFIG_DIR / "scratch_rig.yaml")
    assert not plain.randomization.enabled and rig.randomization.enabled
    assert tuple(rig.randomization.latency_steps) == (0, 3)
    assert rig.sac.privileged_critic and not plain.sac.privileged_critic
    a, b = plain.as_dict(), rig.as_dict()
    for d in (a, b):
        d.pop("randomization")
        d["sac"].pop("privileged_critic")
    assert a == b


@pytest.mark.parametrize("name", SCRATCH)
def test_scratch_config_trains_from_nothing(tmp_path: Path, name: str) -> None:
    """A few hundred steps of each through ``train``: an evaluation every 200 steps, each with
    the curriculum's level."""
    text = {
        "extends": str(CONFIG_DIR / name),  # the committed config, shortened
        "total_steps": 400,
        "sac": {"learning_starts": 100, "buffer_size": 2000},
        "eval": {"every_steps": 200, "seconds": 2.0},
        "env": {"episode_seconds": 2.0},
    }
    path = tmp_path / name
    path.write_text(yaml.safe_dump(text))
    run = tmp_path / "run"
    assert main(["--config", str(path), "--run-dir", str(run), "--no-progress"]) == 0
    rows = list(csv.DictReader((run / "eval.csv").open()))
    assert [int(r["steps"]) for r in rows][:3] == [0, 200, 400]
    assert all(0.0 <= float(r["curriculum_level"]) <= 1.0 for r in rows)


def _differences(a: dict, b: dict, prefix: str = "") -> dict[str, tuple]:
    out: dict[str, tuple] = {}
    for k in sorted(set(a) | set(b)):
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out |= _differences(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out[prefix + k] = (va, vb)
    return out


STAGE2 = {
    "env.slip_weight",
    "curriculum.start_level",
    "eval.selection_conditions",
    "eval.selection_latency_steps",
    "eval.keep_policies",
    "total_steps",
}


@pytest.mark.parametrize(
    ("name", "changed"),
    [
        ("scratch_rig_stage2_feet.yaml", STAGE2),
        ("scratch_rig_stage3_ramps.yaml", STAGE2 | {"env.ramp_episode_fraction"}),
        (
            "scratch_rig_stage4_falls.yaml",
            STAGE2 | {"env.ramp_episode_fraction", "env.fall_penalty"},
        ),
        (
            "scratch_rig_stage5_still.yaml",
            STAGE2
            | {
                "env.ramp_episode_fraction",
                "env.fall_penalty",
                "env.ramp_slip_weight",
                "sac.learning_rate",
            },
        ),
    ],
)
def test_later_stages_change_only_what_they_say_and_stay_without_a_teacher(name, changed):
    """The bundled file's stages 2-5 go on from scratch_rig.yaml's run (--init-from):
    still no demonstrations and no cloning, and only their documented settings differ."""
    base = load_config(CONFIG_DIR / "scratch_rig.yaml")
    stage = load_config(CONFIG_DIR / name)
    assert stage.demonstrations.controller is None and stage.demonstrations.bc_weight == 0.0
    assert stage.sac.actor_lr_scale == 1.0 and stage.randomization == base.randomization
    assert set(_differences(base.as_dict(), stage.as_dict())) == changed


def test_the_stages_chain_in_steps_and_raise_what_they_say():
    """Each stage ends after the one before (--init-from goes on from its step count)."""
    names = [
        "scratch_rig_stage2_feet.yaml",
        "scratch_rig_stage3_ramps.yaml",
        "scratch_rig_stage4_falls.yaml",
        "scratch_rig_stage5_still.yaml",
    ]
    stages = [load_config(CONFIG_DIR / n) for n in names]
    assert [s.total_steps for s in stages] == [125_000, 240_000, 315_000, 335_000]
    assert [s.env.slip_weight for s in stages] == [0.5, 0.5, 2.0, 3.0]
    assert [s.env.ramp_slip_weight for s in stages] == [0.0, 0.0, 0.0, 1.0]
    assert [s.env.ramp_episode_fraction for s in stages] == [0.0, 0.4, 0.7, 0.7]
    assert [s.env.fall_penalty for s in stages] == [0.0, 0.0, 30.0, 30.0]
    assert [s.sac.learning_rate for s in stages] == [3e-4, 3e-4, 3e-4, 1e-4]


def test_the_light_trunk_stage_goes_on_from_stage_5_with_what_it_says():
    """Stage 6 (a candidate): stage 5 with a lighter trunk range, a wider observed velocity
    scale and the light trunk in the selection; still no teacher."""
    stage5 = load_config(CONFIG_DIR / "scratch_rig_stage5_still.yaml")
    stage6 = load_config(CONFIG_DIR / "scratch_rig_stage6_light.yaml")
    assert stage6.demonstrations.controller is None and stage6.demonstrations.bc_weight == 0.0
    assert set(_differences(stage5.as_dict(), stage6.as_dict())) == {
        "total_steps",
        "randomization.trunk_mass_kg",
        "randomization.velocity_scale",
        "eval.selection_trunk_mass",
    }
    assert stage6.total_steps > stage5.total_steps
    assert stage6.randomization.trunk_mass_kg[0] < stage5.randomization.trunk_mass_kg[0]
    assert stage6.randomization.velocity_scale[1] > stage5.randomization.velocity_scale[1]
    assert all(
        m < stage5.randomization.trunk_mass_kg[0] + 0.5
        for *_, m in stage6.eval.selection_trunk_mass
    )
