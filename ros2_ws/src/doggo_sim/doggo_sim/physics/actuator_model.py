"""The simulated joint actuator: the rig's ODrive position cascade, seen at the link.

Derived from :data:`doggo_policy.actuator.ODRIVE` (the settings ``doggo_hw.odrive_setup``
writes to the boards) through the belt's gear ratio G.  The firmware's cascade
(fw-v0.5.4 ``Firmware/MotorControl/controller.cpp``, ``Controller::update``) in motor units:

    vel_des = clamp(pos_gain * (pos_setpoint - pos_estimate), +-vel_limit)      [turn/s]
    torque  = clamp(vel_gain * (vel_des - vel_estimate) + integrator, +-T_max)  [N·m]

with motor turns = G q / 2 pi for a link angle q [rad], is at the link

    vel_des_link = clamp(pos_gain (q* - q), +-vel_limit 2 pi / G)                [rad/s]
    tau_link     = clamp(G^2 vel_gain / 2 pi (vel_des_link - dq) + G integrator, +-G T_max)

:class:`LinkActuator` evaluates that law on Python floats (the world's hot path).  What the
firmware *reports* is modelled too: ``Iq_measured`` times the configured torque constant,
i.e. the controller's own torque output at the read instant, not the physics engine's joint
torque (a motor whose real torque constant differs, the ``strength`` randomisation, changes
the torque produced but not the torque reported).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from doggo_policy import contract
from doggo_policy.actuator import ODRIVE, ODriveSettings


@dataclass(frozen=True)
class LinkActuator:
    """The cascade of one joint in link units (see module docstring)."""

    pos_gain: float  #: [1/s] the position loop gain (unit-free ratio, the same at the link)
    damping: float  #: [N·m·s/rad] G^2 vel_gain / 2 pi
    integrator_gain: float  #: [N·m/rad] G^2 vel_integrator_gain / 2 pi (link torque per rad)
    vel_limit: float  #: [rad/s] vel_limit 2 pi / G
    torque_limit: float  #: [N·m] G current_lim torque_constant

    @classmethod
    def from_odrive(
        cls, s: ODriveSettings = ODRIVE, gear: float = contract.GEAR_RATIO
    ) -> LinkActuator:
        """The link-side law of the ODrive settings through a belt of ratio ``gear``."""
        k = gear * gear / (2.0 * math.pi)
        return cls(
            pos_gain=s.pos_gain,
            damping=k * s.vel_gain,
            integrator_gain=k * s.vel_integrator_gain,
            vel_limit=s.vel_limit * 2.0 * math.pi / gear,
            torque_limit=gear * s.torque_limit_nm,
        )

    @property
    def stiffness(self) -> float:
        """Small-signal link stiffness [N·m/rad] = damping × pos_gain."""
        return self.damping * self.pos_gain

    def velocity_error(self, target: float, q: float, dq: float) -> float:
        """Link velocity error [rad/s] of the cascade (velocity setpoint clamped)."""
        v = self.pos_gain * (target - q)
        vl = self.vel_limit
        return (vl if v > vl else -vl if v < -vl else v) - dq

    def torque(self, target: float, q: float, dq: float) -> float:
        """Link torque [N·m] the controller commands."""
        return self.torques([target], [q], [dq])[0]

    def torques(self, targets: list[float], qs: list[float], dqs: list[float]) -> list[float]:
        """:meth:`torque` of every joint (plain floats: the world's hot path)."""
        pg, kd, vl, lim = self.pos_gain, self.damping, self.vel_limit, self.torque_limit
        out = []
        for t, q, dq in zip(targets, qs, dqs, strict=True):
            v = pg * (t - q)
            tau = kd * ((vl if v > vl else -vl if v < -vl else v) - dq)
            out.append(lim if tau > lim else -lim if tau < -lim else tau)
        return out


@dataclass(frozen=True)
class EncoderModel:
    """What the ODrive's encoder path does to the joint state the bridge reads.

    * Position: the AS5047P in ABI mode counts ``cpr`` edges per motor turn, G x that per link
      turn; ``pos_estimate`` tracks the count, so its error is within half a count.  Modelled
      as rounding to the count.
    * Velocity: ``vel_estimate`` is the encoder PLL's (fw-v0.5.4 ``encoder.cpp``,
      ``Encoder::update``: ``pll_kp = 2 bandwidth``, ``pll_ki = pll_kp^2 / 4``, a critically
      damped loop), whose velocity output is bandwidth^2 s / (s + bandwidth)^2 times the
      position: the true velocity delayed by 2 / bandwidth at the frequencies of balance.
      Modelled as that delay, interpolated between physics steps, plus the PLL's own noise:
      on counts it rings around the true velocity.  Its size, ``velocity_noise_rad_s``, is a
      measurement: the firmware's PLL run at 8 kHz on the sim's joint trajectories (LEVEL at
      100 deg/s, 90 deg and at real10) reads 0.03-0.07 rad/s rms off the true velocity, pooled
      0.05-0.066 (``bench/observation_effects.py``); the env adds it to the observed velocity.
    """

    counts_per_link_rad: float
    velocity_delay_s: float
    velocity_noise_rad_s: float = 0.06

    @classmethod
    def from_odrive(
        cls, s: ODriveSettings = ODRIVE, gear: float = contract.GEAR_RATIO
    ) -> EncoderModel:
        """Encoder resolution and PLL delay of the ODrive settings."""
        return cls(
            counts_per_link_rad=s.encoder_cpr * gear / (2.0 * math.pi),
            velocity_delay_s=2.0 / s.encoder_bandwidth,
        )

    def position(self, q: float) -> float:
        """The position estimate [rad]: the link angle rounded to the encoder count."""
        c = self.counts_per_link_rad
        return round(q * c) / c
