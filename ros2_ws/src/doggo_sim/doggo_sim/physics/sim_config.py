"""The simulated world's settings (:class:`SimConfig`) and the engines it can name.

Below both engines' worlds and the engine seam (:mod:`doggo_sim.physics.engine`), so each of
them can take a config without importing another.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from importlib import metadata

from bench_driver.profiles import BenchGeometry
from doggo_policy import contract
from doggo_policy.actuator import ODRIVE, ODriveSettings
from doggo_sim.physics.actuator_model import EncoderModel, LinkActuator
from doggo_sim.physics.robot_model import BenchParams, RobotParams

#: The engines a world can run on; the first is the default.
ENGINES = ("pybullet", "mujoco")
_DISTRIBUTIONS = {"pybullet": "pybullet", "mujoco": "mujoco"}


def check_engine(name: str) -> str:
    """``name`` if it is an engine, else ValueError naming the choices."""
    if name not in ENGINES:
        raise ValueError(f"unknown engine {name!r}; expected one of {', '.join(ENGINES)}")
    return name


def engine_version(name: str) -> str:
    """The installed version of an engine's Python distribution."""
    return metadata.version(_DISTRIBUTIONS[check_engine(name)])


@dataclass(frozen=True)
class SimConfig:
    """Rates, actuator and model settings of the simulated world."""

    control_rate_hz: float = contract.CONTROL_RATE_HZ
    #: Physics steps per control period (2 -> 5 ms at 100 Hz).  Three steps gave the same tilts
    #: (CG, EG and LEVEL within 0.02 deg at four conditions) at 1.4x the cost.
    physics_substeps: int = 2
    #: The ODrive controller settings the joints run (the rig's, by default).
    odrive: ODriveSettings = ODRIVE
    #: Real / configured torque constant (domain randomisation): scales the torque produced,
    #: not the torque reported (the firmware computes that from Iq and the configured value).
    motor_strength: float = 1.0
    #: Model the encoder count and the PLL's velocity delay in :meth:`DoggoWorld.joint_states`.
    encoder_model: bool = True
    fade_in_s: float = 0.0  #: optional smooth start of sine / random disturbances [s]
    #: PGS iterations per physics step.  Fewer than about 35 leave the standing robot's joints
    #: chattering (joint velocity noise ~0.6 rad/s rms on a still platform at 20-30) and the
    #: foot closures open by 1-4 mm; the solver's cost is about linear in this number.
    solver_iterations: int = 40
    #: Error reduction of joint constraints (the five-bar foot closures); contacts keep 0.2.
    constraint_erp: float = 0.5
    robot: RobotParams = field(default_factory=RobotParams)
    bench: BenchParams = field(default_factory=BenchParams)
    bench_geometry: BenchGeometry = field(default_factory=BenchGeometry)
    #: The physics engine (:data:`ENGINES`); PyBullet trained the policy.
    engine: str = "pybullet"

    def __post_init__(self) -> None:
        check_engine(self.engine)
        if not (self.control_rate_hz > 0 and math.isfinite(self.control_rate_hz)):
            raise ValueError(f"control_rate_hz must be > 0, got {self.control_rate_hz}")
        if int(self.physics_substeps) < 1:
            raise ValueError(f"physics_substeps must be >= 1, got {self.physics_substeps}")
        v = self.motor_strength
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"motor_strength must be finite and > 0, got {v}")
        if self.odrive.vel_integrator_gain != 0.0:
            raise ValueError(
                "the sim does not model the velocity integrator: vel_integrator_gain must be 0"
            )

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def physics_dt(self) -> float:
        return self.control_dt / self.physics_substeps

    @property
    def actuator(self) -> LinkActuator:
        """The joints' cascade at the link, through the robot's belt."""
        return LinkActuator.from_odrive(self.odrive, self.robot.gear_ratio)

    @property
    def encoder(self) -> EncoderModel:
        """The joints' encoder and PLL model."""
        return EncoderModel.from_odrive(self.odrive, self.robot.gear_ratio)

    def digest(self) -> str:
        """Short hash of every setting of this physics (keys caches of sim-trained models)."""
        settings = asdict(self)
        if settings["engine"] == "pybullet":  # the digests from before the engine seam
            del settings["engine"]
        text = json.dumps(settings, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def description(self) -> dict[str, object]:
        """What a result was measured on (``evaluate --json``'s ``"sim"`` object)."""
        act, o = self.actuator, self.odrive
        return {
            "actuator": {
                "link_stiffness_nm_per_rad": act.stiffness,
                "link_damping_nm_s_per_rad": act.damping,
                "link_torque_limit_nm": act.torque_limit,
                "gear_ratio": self.robot.gear_ratio,
                "odrive": {
                    "pos_gain": o.pos_gain,
                    "vel_gain": o.vel_gain,
                    "vel_integrator_gain": o.vel_integrator_gain,
                    "vel_limit": o.vel_limit,
                    "current_limit_a": o.current_limit_a,
                    "torque_constant_nm_per_a": o.torque_constant_nm_per_a,
                },
                "encoder_model": self.encoder_model,
            },
            "physics_rate_hz": 1.0 / self.physics_dt,
            "control_rate_hz": self.control_rate_hz,
            "trunk_mass_kg": self.robot.trunk_mass_kg,
            "foot_contact_stiffness_n_per_m": self.robot.foot_contact_stiffness_n_per_m,
            "foot_contact_damping_n_s_per_m": self.robot.foot_contact_damping_n_s_per_m,
            **self._engine_description(),
        }

    def _engine_description(self) -> dict[str, str]:
        """The engine and its version, named where it is not PyBullet (the default's
        description stays what it was before the engine seam)."""
        if self.engine == "pybullet":
            return {}
        return {"engine": self.engine, "engine_version": engine_version(self.engine)}
