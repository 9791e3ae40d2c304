"""The ODrive firmware's joint estimates, engine-neutral: what the cascade and the bridge read.

The position rounded to the encoder count, the velocity the PLL's, delayed by 2 / bandwidth
and interpolated between the physics steps.  Both engines' worlds step their joints through
:meth:`FirmwareEstimates.drive` (the cascade on the estimates) and read them through
:meth:`FirmwareEstimates.estimates`.
"""

from __future__ import annotations

from doggo_policy import contract
from doggo_sim.physics.actuator_model import EncoderModel, LinkActuator


class FirmwareEstimates:
    """Position and velocity estimates of the eight joints, with the PLL delay's history."""

    def __init__(self, encoder: EncoderModel, physics_dt: float, enabled: bool = True) -> None:
        self._counts = encoder.counts_per_link_rad
        #: Share of a physics step the PLL's delay spans (velocity interpolation weight).
        self._weight = min(1.0, encoder.velocity_delay_s / physics_dt)
        self._enabled = enabled
        self._prev = [0.0] * contract.NUM_JOINTS

    def reset(self) -> None:
        """Forget the velocity history (the joints at rest)."""
        self._prev = [0.0] * contract.NUM_JOINTS

    def estimates(
        self, q: list[float], dq: list[float], advance: bool
    ) -> tuple[list[float], list[float]]:
        """The firmware's estimates of true joint states; with ``advance`` (a physics step,
        not a read) the velocities become the PLL delay's history."""
        prev = self._prev
        if advance:
            self._prev = dq
        if not self._enabled:
            return q, dq
        c, w = self._counts, self._weight
        return [round(x * c) / c for x in q], [
            v + w * (p - v) for v, p in zip(dq, prev, strict=True)
        ]

    def drive(
        self,
        act: LinkActuator,
        targets: list[float],
        q: list[float],
        dq: list[float],
        strength: float,
    ) -> list[float]:
        """The link torques [N·m] the motors produce this physics step: ``act``'s cascade
        (:meth:`LinkActuator.torques`) on the estimates of the true states ``q``, ``dq``, times
        the motor strength; the velocities become the PLL delay's history."""
        eq, edq = self.estimates(q, dq, advance=True)
        return [strength * x for x in act.torques(targets, eq, edq)]
