"""``distill``: the stage after SAC that teaches a policy file to hold its bounds on steep ramps.

Past the feet's friction angle (about 39 deg here) the robot slides off the platform whatever it
does; how long it stays on depends on its posture. LEVEL holds every leg at a length limit there.
SAC's actor does not: the entropy bonus charges a tanh head for saturating, the critic
(gamma 0.8) sees about 0.05 s ahead, and episodes end at 0.3 m of drift, before the slide's last
0.1 m (docs/experiments.md). So it keeps its commands a little off the bounds and lets go as it
slides, and falls 0.1-0.4 deg of bench tilt before LEVEL.

This stage is DAgger with a labelling rule. The file acts (on ramps drawn as in training, on sine
benches over the paper's and the real robot's conditions and on the random bench, at a random
delay of 0-3 periods) and every state is labelled:

- on a ramp, with the bench at ``steep_deg`` or more: LEVEL's command (its gains for the
  episode's delay, run in the shadow of the same observations), where LEVEL holds a joint within
  ``saturated`` of its bound the bound itself (``bound``);
- everywhere else: the source file's own command, so that the file keeps what SAC taught it.

The actor's pre-tanh mean is fitted to those labels (``atanh``) by least squares, for
``rounds`` rounds of collection with the latest actor.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from doggo_policy import contract
from doggo_policy.policy_file import DeterministicActor, load_policy, read_metadata, save_policy
from doggo_sim import cli
from doggo_sim.control.level import LevelController, level_gains_for
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.learning.env_config import (
    MAX_LATENCY_STEPS,
    DisturbanceConfig,
    EpisodeConfig,
    NoiseConfig,
)
from doggo_sim.learning.provenance import git_commit, versions
from doggo_sim.learning.rollout import run_episode, torch_controller

#: Columns of one collected state: observation (28), LEVEL's action (8), bench tilt [deg], ramp.
_OBS = slice(0, contract.OBSERVATION_SIZE)
_LEVEL = slice(contract.OBSERVATION_SIZE, contract.OBSERVATION_SIZE + contract.ACTION_SIZE)
_BENCH, _RAMP = -2, -1


@dataclass(frozen=True)
class DistillSettings:
    """The stage's settings (each an argparse flag of the same name)."""

    rounds: int = 3
    ramp_episodes: int = 8  #: per round, rate and axis drawn as in training
    #: Per round, a sine bench at a delta / epsilon drawn uniformly from these ranges (the 18
    #: paper conditions, the real robot's 18-36 deg/s at 177-179 deg, and between).
    sine_episodes: int = 24
    delta_deg_s: tuple[float, float] = (15.0, 200.0)
    epsilon_deg: tuple[float, float] = (30.0, 180.0)
    random_episodes: int = 4  #: per round, the random bench (Table 5)
    updates: int = 4000  #: gradient steps per round
    steep_deg: float = 30.0  #: bench tilt from which a ramp state gets LEVEL's label
    saturated: float = 0.95  #: |LEVEL's action| from which its label is the bound
    bound: float = 0.9999  #: the label of a saturated joint (its atanh is the target)
    #: The source's own pre-tanh mean is cut at +-this (|command| 0.995): beyond, the command
    #: hardly changes and the fit would chase large numbers for nothing.
    anchor_clip: float = 3.0
    learning_rate: float = 1e-4
    batch_size: int = 512
    ramp_rate_deg_s: tuple[float, float] = (1.0, 5.0)
    #: Observation delays drawn per episode [control periods]: scratch_rig.yaml's range.
    latency_steps: tuple[int, int] = (0, 3)
    ramp_seconds: float = 60.0
    sine_seconds: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        if min(self.rounds, self.updates, self.batch_size) <= 0:
            raise ValueError("rounds, updates and batch_size must be > 0")
        if min(self.ramp_episodes, self.sine_episodes, self.random_episodes) < 0:
            raise ValueError("the episode counts must be >= 0")
        if not (0.0 < self.saturated < 1.0 and 0.0 < self.bound < 1.0):
            raise ValueError("saturated and bound must be in (0, 1)")
        lo, hi = self.latency_steps
        if not 0 <= lo <= hi <= MAX_LATENCY_STEPS:
            raise ValueError(f"latency_steps must be 0 <= low <= high <= {MAX_LATENCY_STEPS}")
        for name in ("delta_deg_s", "epsilon_deg", "ramp_rate_deg_s"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
                raise ValueError(f"{name} must be 0 < low <= high, got {(lo, hi)}")
        if not self.anchor_clip > 0.0:
            raise ValueError("anchor_clip must be > 0")


def _episode_env(kind: str, rng: np.random.Generator, s: DistillSettings) -> DoggoBalanceEnv:
    """A ramp episode (rate and axis drawn by the env), a sine bench or the random bench, at a
    random delay."""
    latency = int(rng.integers(s.latency_steps[0], s.latency_steps[1] + 1))
    if kind == "ramp":
        dist = DisturbanceConfig(
            ramp_episode_fraction=1.0, ramp_episode_rate_deg_s=s.ramp_rate_deg_s
        )
        seconds = s.ramp_seconds
    elif kind == "sine":
        d, e = rng.uniform(*s.delta_deg_s), rng.uniform(*s.epsilon_deg)
        dist = DisturbanceConfig(delta_deg_s=float(d), epsilon_deg=float(e))
        seconds = s.sine_seconds
    else:
        dist, seconds = DisturbanceConfig(mode="random"), s.sine_seconds
    return DoggoBalanceEnv(
        dist, noise=NoiseConfig(latency_steps=latency), episode=EpisodeConfig(seconds=seconds)
    )


def collect_episode(policy: str, kind: str, seed: int, s: DistillSettings) -> np.ndarray:
    """One episode with ``policy`` acting: a row per state (see ``_OBS`` ... ``_RAMP``)."""
    torch.set_num_threads(1)
    act = torch_controller(load_policy(policy).module)
    env = _episode_env(kind, np.random.default_rng(seed), s)
    level = LevelController(level_gains_for(env.noise.latency_steps))
    rows = []

    def labelled(obs: np.ndarray) -> np.ndarray:
        tilt_deg = math.degrees(env.world.tilt_bench())
        label = contract.targets_to_actions(level(obs))
        rows.append(np.r_[obs, label, tilt_deg, float(kind == "ramp")])
        return act(obs)

    try:
        run_episode(env, labelled, seed)
    finally:
        env.close()
    return np.asarray(rows, dtype=np.float32)


def labels(anchor: DeterministicActor, data: torch.Tensor, s: DistillSettings) -> torch.Tensor:
    """Pre-tanh targets of the collected states (the module docstring's rule)."""
    obs, level = data[:, _OBS], data[:, _LEVEL]
    level = torch.where(level.abs() >= s.saturated, torch.sign(level), level)
    level = torch.atanh(torch.clamp(level, -s.bound, s.bound))
    with torch.no_grad():
        own = torch.clamp(anchor.gaussian_mean(obs), -s.anchor_clip, s.anchor_clip)
    steep = (data[:, _RAMP] > 0.5) & (data[:, _BENCH] >= s.steep_deg)
    return torch.where(steep[:, None], level, own)


def fit(
    student: DeterministicActor,
    opt: torch.optim.Optimizer,
    obs: torch.Tensor,
    target: torch.Tensor,
    s: DistillSettings,
) -> float:
    """``s.updates`` steps of least squares on minibatches; returns the last loss."""
    student.train()
    loss = torch.zeros(())
    for _ in range(s.updates):
        idx = torch.randint(0, len(obs), (s.batch_size,))
        loss = torch.mean((student.gaussian_mean(obs[idx]) - target[idx]) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
    student.eval()
    return float(loss.detach())


def _collect_round(policy: str, rnd: int, s: DistillSettings, workers: int) -> list[np.ndarray]:
    base = s.seed * 100_000 + 1000 * rnd
    jobs = [(policy, "ramp", base + i, s) for i in range(s.ramp_episodes)]
    jobs += [(policy, "sine", base + 500 + i, s) for i in range(s.sine_episodes)]
    jobs += [(policy, "random", base + 800 + i, s) for i in range(s.random_episodes)]
    if workers <= 1:
        return [collect_episode(*job) for job in jobs]
    with ProcessPoolExecutor(workers) as ex:
        return list(ex.map(collect_episode, *zip(*jobs, strict=True)))


def load_actor(path: str) -> DeterministicActor:
    """A policy file's actor as a trainable :class:`DeterministicActor`; one whose mean is
    clipped before the tanh (gSDE) is refused, since its bounds could not be reached."""
    module = load_policy(path).module
    if float(getattr(module, "mean_clip", 0.0)) > 0.0:
        raise ValueError(f"{path}: distill needs an actor without a mean clip (gSDE)")
    actor = DeterministicActor()
    actor.load_state_dict(module.state_dict())
    return actor.eval()


def distill(source: str, output: Path, s: DistillSettings, workers: int = 2) -> dict[str, Any]:
    """Run the stage from ``source`` and write ``output`` (and ``output``'s round files beside
    it); returns the record written into its metadata."""
    torch.manual_seed(s.seed)
    student = load_actor(source)
    anchor = copy.deepcopy(student)
    params = list(student.latent.parameters()) + list(student.mu.parameters())
    opt = torch.optim.Adam(params, lr=s.learning_rate)
    data: list[np.ndarray] = []
    current, losses = source, []
    for rnd in range(s.rounds):
        data += _collect_round(current, rnd, s, workers)
        table = torch.as_tensor(np.concatenate(data))
        losses.append(fit(student, opt, table[:, _OBS], labels(anchor, table, s), s))
        current = str(output.with_name(f"{output.stem}_round{rnd}{output.suffix}"))
        _save(student, source, Path(current), s, losses, len(table))
        print(f"round {rnd}: {len(table)} states, loss {losses[-1]:.4f}", flush=True)
    return _save(student, source, output, s, losses, len(table))


def _save(
    actor: DeterministicActor, source: str, path: Path, s: DistillSettings, losses, states: int
) -> dict[str, Any]:
    meta = read_metadata(source)
    prov = dict(meta.get("provenance") or {})
    prov["distilled"] = {
        "source": Path(source).name,
        "source_sha256": hashlib.sha256(Path(source).read_bytes()).hexdigest(),
        "settings": asdict(s),
        "losses": [round(x, 6) for x in losses],
        "states": states,
        "git": git_commit(),
        "versions": versions(),
        "by": "doggo_sim.learning.distill",
    }
    if isinstance(prov.get("stages"), list):  # a staged file's record gains this stage
        prov["stages"] = [*prov["stages"], {"stage": len(prov["stages"]) + 1, "tool": "distill"}]
    save_policy(actor, path, meta.get("training_config"), prov)
    return prov["distilled"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="distill", description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", required=True, help="source policy file (a SAC run's export)")
    ap.add_argument("--output", type=Path, required=True, help="policy file to write")
    ap.add_argument("--workers", type=int, default=2, help="processes for the rollouts")
    for name, default in asdict(DistillSettings()).items():
        flag = "--" + name.replace("_", "-")
        if isinstance(default, tuple):
            ap.add_argument(flag, type=type(default[0]), nargs=2, default=default)
        else:
            ap.add_argument(flag, type=type(default), default=default)
    return ap


@cli.exits_2_on_bad_input("distill")
def main(argv: list[str] | None = None) -> int:
    args = vars(_parser().parse_args(argv))
    policy, output, workers = args.pop("policy"), args.pop("output"), args.pop("workers")
    args = {k: tuple(v) if isinstance(v, list) else v for k, v in args.items()}
    record = distill(policy, output, DistillSettings(**args), workers)
    print(f"wrote {output} (losses {record['losses']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
