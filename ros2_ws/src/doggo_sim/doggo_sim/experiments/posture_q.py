"""REF19: our reimplementation of the table-based balance policy of the paper's reference [19].

The paper describes [19] only in its introduction: "RL was used to optimize a table-based
deterministic policy in the finite discrete state and action spaces according to kinematic
equations, i.e. the optimal actions were selected from 8 alternative actions through kinematic
formulations when the quadruped system reached new states.  Then an ANN is trained using the
obtained pairs of states and actions through supervised learning to approximate the table-based
policy, forming a continuous policy."  Everything below that is not in that sentence is our
assumption, chosen to give the method a fair chance (not a straw man):

States.  The trunk attitude only (roll, pitch of the observed, yaw-free trunk quaternion), each
discretised into 9 bins with edges at +-0.5, +-1.5, +-3 and +-6 deg (81 states).  [19]'s
kinematic equations "merely considered the angles of joints and torso"; joint angles are not in
our state because the posture below is a function of the policy's own action history.

Actions.  8 discrete posture moves, computed through the kinematic equations.  The policy keeps a
posture offset ``u = (u_roll, u_pitch)``: the trunk attitude that the legs compensate.  Hip i at
``(x_i, y_i)`` in the trunk frame gets the leg length
``L_i = L0 - (-x_i sin u_pitch + y_i sin u_roll cos u_pitch)`` (the hip height that a trunk tilt
u produces, removed), and five-bar inverse kinematics (:func:`kinematics.inverse_kinematics` of
the foot point ``(0, -L_i)``) gives both joint targets of the leg.  Action k moves ``u`` by
``step_deg * (cos 45k deg, sin 45k deg)`` per control period: k = 0/4 lower the left / the right
leg pair (roll), k = 2/6 raise the front / the back pair (pitch), odd k the diagonal pairs.
``u`` is bounded to ``+-max_offset_deg`` and leg lengths to the LEVEL baseline's range.

Table optimisation by RL.  Tabular Q-learning in the same PyBullet env as the other groups,
at the training condition of EG (delta = 100 deg/s, epsilon = 90 deg), epsilon-greedy,
reward ``-theta_z`` of the trunk in degrees per control period, a decision every control
period (100 Hz), a small seeded budget (``Ref19Config.episodes`` x ``episode_seconds``).
"According to kinematic equations": the table starts from the kinematic prediction
``Q0(s, a) = -||att(s) - H step dir(a)|| / (1 - gamma)`` (the attitude that holding action a for
H periods would leave, by the kinematic model d att = -d u), which Q-learning then corrects.
The deterministic table policy is ``argmax_a Q(s, a)``.

Supervised MLP.  A 2-32-32-8 tanh MLP (inputs roll, pitch in units of 5 deg) is fitted by
cross-entropy to the table's (state, action) pairs: every bin centre plus uniformly jittered
points inside each bin (the outer, open bins use a 4 deg wide band), full-batch Adam, seeded.
At run time the MLP (numpy forward pass) picks the action from the continuous attitude, which
is how [19] turns the table into a continuous policy; the action set stays discrete.

Files.  :func:`train` returns a :class:`Ref19Model`, saved as one ``.npz`` (Q table, table
actions, MLP weights, config as JSON).  :func:`load_or_train` caches the model under
``$XDG_CACHE_HOME/doggo_sim`` keyed by the config hash and the physics' (``SimConfig.digest``), so every process of an evaluation uses
the same model and the same seed always gives the same table.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from doggo_policy import contract
from doggo_policy.kinematics import foot_position, inverse_kinematics
from doggo_policy.orientation import to_rpy
from doggo_sim.physics.robot_model import RobotParams

NUM_ACTIONS = 8
ACTION_NAMES = (
    "roll+: left pair down, right pair up",
    "roll+pitch+: front-right up, back-left down",
    "pitch+: front pair up, back pair down",
    "roll-pitch+: front-left up, back-right down",
    "roll-: left pair up, right pair down",
    "roll-pitch-: back-right up, front-left down",
    "pitch-: back pair up, front pair down",
    "roll+pitch-: back-left up, front-right down",
)
_DIRS = np.array(
    [(math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)) for k in range(NUM_ACTIONS)]
)


@dataclass(frozen=True)
class Ref19Config:
    """Discretisation, action and learning settings of REF19 (see module docstring)."""

    bin_edges_deg: tuple[float, ...] = (-6.0, -3.0, -1.5, -0.5, 0.5, 1.5, 3.0, 6.0)
    step_deg: float = 0.12  #: posture change per control period (12 deg/s)
    max_offset_deg: float = 15.0
    min_length_m: float = 0.10
    max_length_m: float = 0.20
    prior_horizon: int = 10  #: H of the kinematic prior [control periods]
    episodes: int = 8
    episode_seconds: float = 8.0
    delta_deg_s: float = 100.0
    epsilon_deg: float = 90.0
    alpha: float = 0.1
    gamma: float = 0.9
    explore: float = 0.1
    seed: int = 0
    hidden: tuple[int, ...] = (32, 32)
    mlp_epochs: int = 1500
    mlp_jitter: int = 20  #: jittered samples per bin besides its centre
    extra: dict[str, float] = field(default_factory=dict)

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:12]

    @property
    def num_bins(self) -> int:
        return len(self.bin_edges_deg) + 1


def bin_index(angle_deg: float, edges: tuple[float, ...]) -> int:
    """Bin of an angle: 0 below the first edge ... len(edges) above the last."""
    return int(np.searchsorted(np.asarray(edges), angle_deg, side="right"))


def bin_centres(edges: tuple[float, ...], outer_width: float = 4.0) -> list[float]:
    """Representative angle of every bin (outer bins: ``outer_width`` beyond the last edge)."""
    e = list(edges)
    return (
        [e[0] - outer_width / 2]
        + [(a + b) / 2 for a, b in itertools.pairwise(e)]
        + [e[-1] + outer_width / 2]
    )


def bin_ranges(edges: tuple[float, ...], outer_width: float = 4.0) -> list[tuple[float, float]]:
    e = list(edges)
    return [(e[0] - outer_width, e[0]), *list(itertools.pairwise(e)), (e[-1], e[-1] + outer_width)]


def state_index(roll_deg: float, pitch_deg: float, cfg: Ref19Config) -> int:
    return bin_index(roll_deg, cfg.bin_edges_deg) * cfg.num_bins + bin_index(
        pitch_deg, cfg.bin_edges_deg
    )


def kinematic_prior(cfg: Ref19Config) -> np.ndarray:
    """Q0 [states, actions] from the kinematic model (see module docstring)."""
    c = bin_centres(cfg.bin_edges_deg)
    n = cfg.num_bins
    q = np.zeros((n * n, NUM_ACTIONS))
    lead = cfg.prior_horizon * cfg.step_deg
    for i, r in enumerate(c):
        for j, p in enumerate(c):
            after = np.array([r, p]) - lead * _DIRS
            q[i * n + j] = -np.linalg.norm(after, axis=1) / (1.0 - cfg.gamma)
    return q


class PostureActuator:
    """Posture offset u, integrated from discrete actions, to joint targets via five-bar IK."""

    def __init__(self, cfg: Ref19Config, robot: RobotParams | None = None) -> None:
        robot = robot or RobotParams()
        self.cfg = cfg
        self.hips = [robot.hip_position(leg)[:2] for leg in contract.LEG_NAMES]
        m = contract.NOMINAL_POSITIONS
        self.l0 = -foot_position(m[0], m[1])[1]
        self.u = np.zeros(2)

    def reset(self) -> None:
        self.u[:] = 0.0

    def leg_lengths(self) -> list[float]:
        ur, up = self.u
        c = self.cfg
        out = []
        for x, y in self.hips:
            h = -x * math.sin(up) + y * math.sin(ur) * math.cos(up)
            out.append(min(c.max_length_m, max(c.min_length_m, self.l0 - h)))
        return out

    def apply(self, action: int) -> np.ndarray:
        """Move the posture by one action and return the 8 joint targets [rad]."""
        lim = math.radians(self.cfg.max_offset_deg)
        self.u = np.clip(self.u + math.radians(self.cfg.step_deg) * _DIRS[action], -lim, lim)
        targets = np.empty(contract.NUM_JOINTS)
        for i, length in enumerate(self.leg_lengths()):
            targets[2 * i], targets[2 * i + 1] = inverse_kinematics(0.0, -length)
        return np.clip(targets, contract.JOINT_LOWER_RAD, contract.JOINT_UPPER_RAD)


def attitude_deg(obs: np.ndarray) -> tuple[float, float]:
    roll, pitch, _ = to_rpy(np.asarray(obs, dtype=np.float64)[contract.OBS_QUATERNION])
    return math.degrees(roll), math.degrees(pitch)


@dataclass
class Ref19Model:
    """A trained REF19: Q table, its greedy actions and the MLP fitted to them."""

    cfg: Ref19Config
    q: np.ndarray
    visits: np.ndarray
    weights: list[np.ndarray]
    biases: list[np.ndarray]

    @property
    def table(self) -> np.ndarray:
        return np.argmax(self.q, axis=1)

    def mlp_logits(self, roll_deg: np.ndarray, pitch_deg: np.ndarray) -> np.ndarray:
        h = np.stack([np.asarray(roll_deg) / 5.0, np.asarray(pitch_deg) / 5.0], axis=-1)
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=False)):
            h = h @ w + b
            if k < len(self.weights) - 1:
                h = np.tanh(h)
        return h

    def mlp_action(self, roll_deg: float, pitch_deg: float) -> int:
        return int(np.argmax(self.mlp_logits(np.array([roll_deg]), np.array([pitch_deg]))[0]))

    def table_action(self, roll_deg: float, pitch_deg: float) -> int:
        return int(self.table[state_index(roll_deg, pitch_deg, self.cfg)])

    def training_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bin-centre (roll, pitch) [deg] of every state and the table's action there."""
        c = bin_centres(self.cfg.bin_edges_deg)
        rr, pp = np.meshgrid(c, c, indexing="ij")
        return rr.reshape(-1), pp.reshape(-1), self.table

    def agreement(self) -> float:
        """Fraction of training states where the MLP picks the table's action."""
        r, p, a = self.training_states()
        return float(np.mean(np.argmax(self.mlp_logits(r, p), axis=1) == a))

    def save(self, path: str | os.PathLike) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"q": self.q, "visits": self.visits}
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=False)):
            arrays[f"w{k}"], arrays[f"b{k}"] = w, b
        cfg = json.dumps(asdict(self.cfg))
        tmp = path.with_name(path.name + f".tmp{os.getpid()}.npz")
        np.savez(tmp, cfg=np.array(cfg), layers=np.array(len(self.weights)), **arrays)  # type: ignore[arg-type]  # numpy's stub matches **arrays against allow_pickle
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Ref19Model:
        with np.load(path) as z:
            raw = json.loads(str(z["cfg"]))
            for key in ("bin_edges_deg", "hidden"):
                raw[key] = tuple(raw[key])
            n = int(z["layers"])
            return cls(
                Ref19Config(**raw),
                z["q"].copy(),
                z["visits"].copy(),
                [z[f"w{k}"].copy() for k in range(n)],
                [z[f"b{k}"].copy() for k in range(n)],
            )


class Ref19Controller:
    """obs (28) -> joint targets (8): MLP action choice, then the posture actuator."""

    def __init__(self, model: Ref19Model, use_table: bool = False) -> None:
        self.model = model
        self.use_table = use_table
        self.actuator = PostureActuator(model.cfg)

    def reset(self) -> None:
        self.actuator.reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        r, p = attitude_deg(obs)
        m = self.model
        a = m.table_action(r, p) if self.use_table else m.mlp_action(r, p)
        return self.actuator.apply(a)


def q_learning(cfg: Ref19Config) -> tuple[np.ndarray, np.ndarray]:
    """Tabular Q-learning in the sim from the kinematic prior; returns (Q, visit counts)."""
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.learning.env_config import DisturbanceConfig, EpisodeConfig

    rng = np.random.default_rng(cfg.seed)
    q = kinematic_prior(cfg)
    visits = np.zeros(q.shape, dtype=np.int64)
    env = DoggoBalanceEnv(
        DisturbanceConfig(delta_deg_s=cfg.delta_deg_s, epsilon_deg=cfg.epsilon_deg),
        episode=EpisodeConfig(seconds=cfg.episode_seconds),
    )
    try:
        for ep in range(cfg.episodes):
            obs, _ = env.reset(seed=cfg.seed * 1000 + 17 + ep)
            act = PostureActuator(cfg)
            s = state_index(*attitude_deg(obs), cfg)
            while True:
                if rng.random() < cfg.explore:
                    a = int(rng.integers(NUM_ACTIONS))
                else:
                    a = int(np.argmax(q[s]))
                obs, _, term, trunc, info = env.step(contract.targets_to_actions(act.apply(a)))
                s2 = state_index(*attitude_deg(obs), cfg)
                reward = -math.degrees(info["tilt_robot_rad"])
                target = reward if term else reward + cfg.gamma * float(np.max(q[s2]))
                q[s, a] += cfg.alpha * (target - q[s, a])
                visits[s, a] += 1
                s = s2
                if term or trunc:
                    break
    finally:
        env.close()
    return q, visits


def fit_mlp(cfg: Ref19Config, table: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Supervised cross-entropy fit of the MLP to the table (seeded, full batch)."""
    import torch

    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed + 1)
    n = cfg.num_bins
    centres = bin_centres(cfg.bin_edges_deg)
    ranges = bin_ranges(cfg.bin_edges_deg)
    xs, ys = [], []
    for i in range(n):
        for j in range(n):
            a = int(table[i * n + j])
            xs.append((centres[i], centres[j]))
            ys.append(a)
            for _ in range(cfg.mlp_jitter):
                xs.append((rng.uniform(*ranges[i]), rng.uniform(*ranges[j])))
                ys.append(a)
    x = torch.tensor(np.array(xs) / 5.0, dtype=torch.float32)
    y = torch.tensor(ys, dtype=torch.long)
    # Bin centres count as much as all their jittered samples together.
    w = torch.ones(len(ys))
    w[:: cfg.mlp_jitter + 1] = float(cfg.mlp_jitter)
    layers: list[torch.nn.Module] = []
    last = 2
    for h in cfg.hidden:
        layers += [torch.nn.Linear(last, h), torch.nn.Tanh()]
        last = h
    layers.append(torch.nn.Linear(last, NUM_ACTIONS))
    net = torch.nn.Sequential(*layers)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    loss_fn = torch.nn.CrossEntropyLoss(reduction="none")
    for _ in range(cfg.mlp_epochs):
        opt.zero_grad()
        loss = (loss_fn(net(x), y) * w).sum() / w.sum()
        loss.backward()
        opt.step()
    lin = [m for m in net if isinstance(m, torch.nn.Linear)]
    weights = [m.weight.detach().numpy().T.astype(np.float64).copy() for m in lin]
    biases = [m.bias.detach().numpy().astype(np.float64).copy() for m in lin]
    return weights, biases


def train(cfg: Ref19Config | None = None) -> Ref19Model:
    """Q-learning of the table, then the supervised MLP."""
    cfg = cfg or Ref19Config()
    q, visits = q_learning(cfg)
    weights, biases = fit_mlp(cfg, np.argmax(q, axis=1))
    return Ref19Model(cfg, q, visits, weights, biases)


def default_model_path(cfg: Ref19Config | None = None) -> Path:
    cfg = cfg or Ref19Config()
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "doggo_sim"
    from doggo_sim.physics.world import SimConfig

    # Keyed by the physics too: a model learned on other physics is never reused.
    return base / f"ref19_{cfg.digest()}_sim{SimConfig().digest()}.npz"


def load_or_train(path: str | os.PathLike | None = None, cfg: Ref19Config | None = None) -> Path:
    """Path of a REF19 model file, training and saving it first when it does not exist."""
    p = Path(path) if path else default_model_path(cfg)
    if not p.exists():
        train(cfg).save(p)
    return p


def main(argv: list[str] | None = None) -> int:
    """``ros2 run doggo_sim train_posture_q [--out PATH] [--episodes N]``: train and summarise."""
    import argparse

    from doggo_sim import cli

    ap = argparse.ArgumentParser(
        prog="train_posture_q", description="train the REF19 table policy + MLP"
    )
    ap.add_argument("--out", type=Path, help="model file (default: the cache)")
    ap.add_argument("--episodes", type=int, default=Ref19Config.episodes)
    cli.add_seed(ap)
    args = ap.parse_args(argv)
    cfg = Ref19Config(episodes=args.episodes, seed=args.seed)
    model = train(cfg)
    out = args.out or default_model_path(cfg)
    model.save(out)
    n = cfg.num_bins
    print(f"saved {out}; MLP/table agreement on training states {100 * model.agreement():.1f} %")
    print(f"visited states {int((model.visits.sum(1) > 0).sum())}/{n * n}")
    arrows = "→↗↑↖←↙↓↘"
    c = bin_centres(cfg.bin_edges_deg)
    print("table action (rows: roll bins, cols: pitch bins; arrow = posture move in roll/pitch)")
    for i in range(n):
        print(f"{c[i]:6.1f} " + " ".join(arrows[model.table[i * n + j]] for j in range(n)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
