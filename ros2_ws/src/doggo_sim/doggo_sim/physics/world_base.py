"""What both engines' worlds compute the same way from their own state: the joint-target
check, the bench clock and profile, the tilts and the leg coordinates.  Each world
(:class:`~doggo_sim.physics.world.DoggoWorld`, :class:`~doggo_sim.physics.mujoco_world.MujocoWorld`)
supplies its physics: :meth:`WorldBase.trunk_pose`, :meth:`WorldBase.platform_orientation`,
:meth:`WorldBase.joint_states`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from bench_driver.profiles import DisturbanceProfile, platform_pose
from doggo_policy import contract
from doggo_policy.kinematics import motors_to_leg
from doggo_policy.metrics import tilt_from_quaternion

if TYPE_CHECKING:
    from doggo_sim.physics.sim_config import SimConfig

_LOWER = np.array(contract.JOINT_LOWER_RAD)
_UPPER = np.array(contract.JOINT_UPPER_RAD)


def checked_targets(targets: np.ndarray | list[float] | tuple[float, ...]) -> np.ndarray:
    """Joint targets as every world takes them: eight finite values [rad], clamped to the
    contract's range (ValueError otherwise)."""
    tgt = np.asarray(targets, dtype=float)
    if tgt.shape != (contract.NUM_JOINTS,):
        raise ValueError(f"expected {contract.NUM_JOINTS} joint targets, got shape {tgt.shape}")
    if not np.isfinite(tgt).all():
        raise ValueError(f"non-finite joint targets {tgt.tolist()}")
    return np.minimum(np.maximum(tgt, _LOWER), _UPPER)


def smoothstep(x: float) -> float:
    """0 below 0, 1 above 1, the cubic 3x^2 - 2x^3 between (the disturbance's fade-in)."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


class WorldBase:
    """The parts of a world that do not depend on its engine."""

    cfg: SimConfig
    t: float
    frozen: bool
    profile: DisturbanceProfile
    _strokes: tuple[float, float, float]
    _bench_next: np.ndarray  #: platform joint targets at the next control period

    def trunk_pose(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        raise NotImplementedError  # the engine's

    def platform_orientation(self) -> tuple[float, float, float, float]:
        raise NotImplementedError  # the engine's

    def joint_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError  # the engine's

    def _bench_targets(self, t: float) -> np.ndarray:
        """Platform joint targets (z, pitch, roll) at time t."""
        strokes = self.profile.strokes(0.0 if self.frozen else t)
        if self.profile.cfg.mode in ("sine", "random") and self.cfg.fade_in_s > 0:
            env = smoothstep(t / self.cfg.fade_in_s)
            strokes = tuple(s * env for s in strokes)  # type: ignore[assignment]  # still three
        self._strokes = strokes
        z, roll, pitch = platform_pose(strokes, self.cfg.bench_geometry)
        return np.array([z, pitch, roll])

    def start_disturbance(self, profile: DisturbanceProfile | None = None) -> None:
        """Start (or restart) the profile from its time zero now; the robot keeps its state."""
        if profile is not None:
            self.profile = profile
        self.frozen = False
        self.t = 0.0
        self._bench_next = self._bench_targets(0.0)

    def bench_strokes(self) -> tuple[float, float, float]:
        """The three actuator strokes [m] commanded for the current period."""
        return self._strokes

    def tilt_robot(self) -> float:
        """theta_z of the trunk [rad]."""
        return tilt_from_quaternion(self.trunk_pose()[1])

    def tilt_bench(self) -> float:
        """theta_z of the platform [rad]."""
        return tilt_from_quaternion(self.platform_orientation())

    def leg_coordinates(self) -> list[tuple[float, float]]:
        """(theta, gamma) of each leg from the current joint positions."""
        q, _, _ = self.joint_states()
        return [motors_to_leg(q[2 * i], q[2 * i + 1]) for i in range(len(contract.LEG_NAMES))]
