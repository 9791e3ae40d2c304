"""The sim's physical parameters a recording can identify, and their overlay file.

``sim_params.yaml`` (written by ``identify``; read by ``replay``, ``evaluate``, ``report`` and
``emulated_rig`` with ``--sim-params``, by ``train`` as ``env.sim_params`` and by ``sim_node`` as
its ``sim_params`` parameter, all through :func:`load_overlay`) holds any of the fields of
:class:`SimParams`, SI units::

    trunk_mass_kg: 4.5
    motor_strength: 0.9
    latency_steps: 3
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from doggo_sim.learning.env_config import MAX_LATENCY_STEPS
from doggo_sim.physics.robot_model import REAL_TRUNK_MASS_KG, RobotParams


@dataclass(frozen=True)
class SimParams:
    """Physical parameters of one replay (defaults: the sim's own model)."""

    trunk_mass_kg: float = REAL_TRUNK_MASS_KG
    motor_strength: float = 1.0  #: real / configured torque constant
    latency_steps: int = 0  #: observation delay [control periods]
    foot_stiffness_scale: float = 1.0  #: factor on the feet's contact stiffness
    imu_mount_roll_rad: float = 0.0  #: roll error of the IMU mount
    imu_mount_pitch_rad: float = 0.0  #: pitch error of the IMU mount
    #: The rubber feet's Coulomb friction coefficient (combined with the platform's).
    foot_friction: float = RobotParams().foot_friction
    #: Coulomb friction of each motor joint [N·m at the link]; the model has none.
    joint_friction_nm: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
        for name in ("trunk_mass_kg", "motor_strength", "foot_stiffness_scale", "foot_friction"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.joint_friction_nm < 0:
            raise ValueError(f"joint_friction_nm must be >= 0, got {self.joint_friction_nm}")
        if int(self.latency_steps) != self.latency_steps or not (
            0 <= self.latency_steps <= MAX_LATENCY_STEPS
        ):
            raise ValueError(
                f"latency_steps must be an integer in [0, {MAX_LATENCY_STEPS}], "
                f"got {self.latency_steps}"
            )

    def with_values(self, **values: float) -> SimParams:
        """A copy with some fields set (``latency_steps`` rounded to an integer)."""
        if "latency_steps" in values:
            steps = values["latency_steps"]
            if not (isinstance(steps, int | float) and math.isfinite(steps)):
                raise ValueError(f"latency_steps must be a finite number, got {steps!r}")
            values["latency_steps"] = int(round(steps))
        return replace(self, **values)  # type: ignore[arg-type]  # latency_steps: int above

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


FIELD_NAMES = tuple(f.name for f in fields(SimParams))


def load_sim_params(path: Path | str) -> SimParams:
    """The overlay file at ``path``; ValueError names an unknown key or a bad value."""
    import yaml

    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of parameter: value")
    unknown = sorted(set(data) - set(FIELD_NAMES))
    if unknown:
        raise ValueError(f"{path}: unknown parameters {unknown}; known: {list(FIELD_NAMES)}")
    return SimParams().with_values(**data)


def load_overlay(path: Path | str, what: str = "--sim-params") -> SimParams:
    """:func:`load_sim_params` for a tool's flag or a node's parameter ``what``: any problem
    with the file (missing, not YAML, an unknown key, a bad value) is one ValueError line,
    ``"<what>: <reason>"``."""
    import yaml

    try:
        return load_sim_params(path)
    except (OSError, yaml.YAMLError, TypeError, ValueError) as exc:
        reason = " ".join(str(exc).split())
        where = "" if str(path) in reason else f"{path}: "
        raise ValueError(f"{what}: {where}{reason}") from None


def overlay_record(path: Path | str, params: SimParams) -> dict[str, Any]:
    """The overlay as the tools' JSON shows it (their ``"sim"`` block's ``sim_params``)."""
    return {"file": str(path), **params.as_dict()}


def save_sim_params(params: SimParams, path: Path | str, comment: str = "") -> Path:
    """Write ``params`` as an overlay file (every field)."""
    import yaml

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    path.write_text(head + yaml.safe_dump(params.as_dict(), sort_keys=False))
    return path


def apply_to_env(env: Any, params: SimParams) -> None:
    """Put the physics of ``params`` into a ``DoggoBalanceEnv`` without randomisation.

    Its world keeps the motor strength, foot stiffness and frictions over resets, and the env keeps its
    IMU mount rotation where randomisation is off; the trunk mass and the delay go into the
    env's configs instead (``EpisodeConfig.trunk_mass_kg``, ``NoiseConfig.latency_steps``).
    """
    from doggo_policy.orientation import from_rpy

    if env.randomization.enabled:
        raise ValueError("a sim_params overlay applies to an env without randomisation")
    apply_to_world(env.world, params, trunk_mass=False)
    env._mount = from_rpy(params.imu_mount_roll_rad, params.imu_mount_pitch_rad, 0.0)


def apply_to_world(world: Any, params: SimParams, trunk_mass: bool = True) -> None:
    """Put the world-side physics of ``params`` into a world of either engine (``DoggoWorld``,
    ``MujocoWorld``): motor strength, foot stiffness, foot and joint friction and, with
    ``trunk_mass``, the trunk mass; each stays over the world's resets."""
    if trunk_mass:
        world.set_trunk_mass(params.trunk_mass_kg)
    world.set_motor_strength(params.motor_strength)
    world.set_foot_stiffness_scale(params.foot_stiffness_scale)
    world.set_friction(params.foot_friction)
    world.set_joint_friction(params.joint_friction_nm)
