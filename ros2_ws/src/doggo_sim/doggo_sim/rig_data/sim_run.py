"""A policy on the sim's world with given physical parameters, as a :class:`Trace`.

The loop of the balance node on the rig, without noise: each period it reads the joints and
the IMU as the ODrive bridge and the IMU node report them (encoder count, PLL velocity,
controller torque; the trunk orientation turned by the IMU mount error), hands the controller
the reading ``latency_steps`` periods old, and applies its targets for one period.  The robot
first settles for ``settle_s`` on the platform held at the profile's first pose, as
``DoggoBalanceEnv`` does.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from bench_driver.profiles import DisturbanceProfile
from doggo_policy import contract
from doggo_policy.observation import build_observation
from doggo_policy.orientation import from_rpy, multiply
from doggo_sim.physics.world import DoggoWorld
from doggo_sim.rig_data.sim_params import SimParams
from doggo_sim.rig_data.trace import Trace

#: observation (28) -> joint targets (8) [rad]; None holds the nominal pose (a CG run)
Controller = Callable[[np.ndarray], np.ndarray] | None
SETTLE_S = 0.5


def policy_controller(path: str | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """The policy file at ``path`` (None: the bundled one) as a controller."""
    import torch

    from doggo_policy.policy_file import bundled_policy_path, load_policy
    from doggo_sim.learning.rollout import torch_controller

    torch.set_num_threads(1)
    return torch_controller(load_policy(path or bundled_policy_path()).module)


def apply_params(world: DoggoWorld, params: SimParams) -> None:
    """Set the world's trunk mass, motor strength, foot stiffness and frictions to ``params``."""
    world.set_trunk_mass(params.trunk_mass_kg)
    world.set_motor_strength(params.motor_strength)
    world.set_foot_stiffness_scale(params.foot_stiffness_scale)
    world.set_friction(params.foot_friction)
    world.set_joint_friction(params.joint_friction_nm)


def _row(world: DoggoWorld, mount: tuple[float, ...], t: float) -> dict[str, Any]:
    q, dq, tau = world.joint_states()
    quat = multiply(world.trunk_pose()[1], mount)
    return {
        "t": t,
        "trunk_quat": quat,
        "bench_quat": world.platform_orientation(),
        "strokes": world.bench_strokes(),
        "q": q,
        "dq": dq,
        "tau": tau,
    }


def run_sim(
    world: DoggoWorld,
    profile: DisturbanceProfile,
    params: SimParams,
    controller: Controller,
    seconds: float,
    settings: dict[str, str] | None = None,
) -> Trace:
    """Run ``controller`` on ``world`` under ``profile`` for ``seconds`` (see module doc)."""
    apply_params(world, params)
    mount = from_rpy(params.imu_mount_roll_rad, params.imu_mount_pitch_rad, 0.0)
    world.reset(profile, frozen=True)
    hold = contract.nominal_array()
    for _ in range(int(round(SETTLE_S / world.cfg.control_dt))):
        world.step(hold)
    world.start_disturbance()
    queue: deque[np.ndarray] = deque(maxlen=params.latency_steps + 1)
    rows = []
    for k in range(int(round(seconds / world.cfg.control_dt))):
        row = _row(world, mount, k * world.cfg.control_dt)
        queue.append(build_observation(row["q"], row["dq"], row["tau"], row["trunk_quat"]))
        target = hold if controller is None else controller(queue[0].astype(np.float32))
        row["command"] = contract.clamp_joint_targets(list(target))
        world.step(np.asarray(row["command"]))
        rows.append(row)
    return Trace.from_rows(rows, settings or {})
