"""The engine seam: one world API (:class:`World`), two physics engines behind it.

``pybullet`` is :class:`~doggo_sim.physics.world.DoggoWorld` (the trained-on plant, the
default), ``mujoco`` :class:`~doggo_sim.physics.mujoco_world.MujocoWorld`, generated from the
same parameters.  :func:`make_world` builds the one a :class:`SimConfig` names.
"""

from __future__ import annotations

from importlib import metadata
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from bench_driver.profiles import DisturbanceProfile
    from doggo_sim.physics.world import SimConfig

#: The engines a world can run on; the first is the default.
ENGINES = ("pybullet", "mujoco")
_DISTRIBUTIONS = {"pybullet": "pybullet", "mujoco": "mujoco"}


class World(Protocol):
    """What the env, the evaluation, the sim node and the emulated rig use of a world."""

    cfg: SimConfig
    t: float
    profile: DisturbanceProfile

    def reset(
        self,
        profile: DisturbanceProfile | None = None,
        joint_positions: tuple[float, ...] | list[float] | None = None,
        frozen: bool = False,
    ) -> None: ...
    def start_disturbance(self, profile: DisturbanceProfile | None = None) -> None: ...
    def step(self, targets: np.ndarray | list[float] | tuple[float, ...]) -> None: ...
    def joint_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
    def trunk_pose(self) -> tuple[tuple[float, ...], tuple[float, ...]]: ...
    def trunk_velocity(self) -> tuple[tuple[float, ...], tuple[float, ...]]: ...
    def platform_orientation(self) -> tuple[float, float, float, float]: ...
    def platform_state(self) -> tuple[tuple[float, ...], ...]: ...
    def bench_strokes(self) -> tuple[float, float, float]: ...
    def tilt_robot(self) -> float: ...
    def tilt_bench(self) -> float: ...
    def feet_in_contact(self) -> int: ...
    def foot_slip_speed(self) -> float: ...
    def stance_on_platform(self) -> tuple[float, float]: ...
    def constraint_error(self) -> float: ...
    def set_trunk_mass(self, mass_kg: float) -> None: ...
    def set_friction(self, foot_friction: float) -> None: ...
    def set_joint_friction(self, torque_nm: float) -> None: ...
    def set_motor_strength(self, strength: float) -> None: ...
    def set_foot_stiffness_scale(self, scale: float) -> None: ...
    def close(self) -> None: ...


def check_engine(name: str) -> str:
    """``name`` if it is an engine, else ValueError naming the choices."""
    if name not in ENGINES:
        raise ValueError(f"unknown engine {name!r}; expected one of {', '.join(ENGINES)}")
    return name


def engine_version(name: str) -> str:
    """The installed version of an engine's Python distribution."""
    return metadata.version(_DISTRIBUTIONS[check_engine(name)])


def make_world(cfg: SimConfig | None = None, gui: bool = False) -> World:
    """The world of ``cfg.engine`` (PyBullet unless the config says otherwise)."""
    from doggo_sim.physics.world import DoggoWorld, SimConfig

    cfg = cfg or SimConfig()
    if check_engine(cfg.engine) == "mujoco":
        from doggo_sim.physics.mujoco_world import MujocoWorld

        return MujocoWorld(cfg, gui=gui)
    return DoggoWorld(cfg, gui=gui)
