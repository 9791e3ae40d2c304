"""What moves the rotor of an emulated axis.

Two kinds of plant:

- :class:`MotorPlant` (the default): the rotor's mechanics only.  The emulated firmware
  (:mod:`.controller`, ``Controller::update``) computes the torque from the board's own
  gains and limits every :data:`CONTROL_DT_S`, and the plant integrates it.  So the gains,
  the velocity limit and the current limit written to a board are exercised.
- :class:`AxisPlant` (a protocol): a physics simulator that runs its own copy of the cascade
  (``doggo_sim``'s world, from ``doggo_policy.actuator.ODRIVE``) and takes a position target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

#: Integration step of the emulated control loop [s].  The firmware runs at 8 kHz; 1 kHz
#: keeps four boards affordable in Python, and the velocity loop's pole at
#: vel_gain / (2π J) = 127 /s (the rig's gains, J = 1e-4 kg·m²) is well inside 1 kHz Euler.
CONTROL_DT_S = 1.0e-3
#: A gap longer than this between accesses has settled: only its last part is integrated.
SETTLE_S = 0.2


class AxisPlant(Protocol):
    """A plant that runs its own cascade: called at every access with the board's clock."""

    def advance(
        self, now: float, armed: bool, input_pos_turns: float, current_lim_a: float
    ) -> tuple[float, float, float]:
        """Bring the axis to time ``now`` [s]; return motor (pos [turns], vel [turns/s], Iq [A]).

        ``armed`` is true while current flows: in CLOSED_LOOP_CONTROL the plant should track
        ``input_pos_turns`` with at most ``current_lim_a`` (in velocity control the target is
        the axis's own latest position: the simulator's position term is zero at each access
        and grows only until the next, so damping is approximated, not exact; its own
        current limit applies); during an
        encoder offset calibration ``input_pos_turns`` is the open-loop scan's rotor angle and
        ``current_lim_a`` the calibration current.  When false, no current flows.  Iq is the
        current in the encoder's frame (torque / Kt).
        """
        ...


@dataclass
class MotorPlant:
    """A rotor (plus the link reflected through the belt) driven by the firmware's torque.

    ``J · dω/dt = τ − load − b · ω`` in motor units (turns, N·m).  The constant
    ``load_torque_nm`` acts only while current flows (the emulator has no joint stops: a load
    acting on an idle axis would spin it away); ``friction_per_s`` is a viscous friction
    ``b = friction_per_s · 2π · J`` in every state.

    The open-loop states (encoder offset scan, lock-in spin) drive the rotor along the
    field's angle: :meth:`follow` tracks it with natural frequency ``omega_n`` and damping
    ``zeta``, the field's own speed fed forward, at most the calibration current (a stand-in
    for the rotor dragged by the field; the magnetic spring itself is not modelled).
    """

    inertia_kg_m2: float = 1.0e-4  #: rotor + reflected link inertia, motor side
    load_torque_nm: float = 0.0  #: constant motor-side load while current flows
    friction_per_s: float = 20.0  #: viscous friction / inertia [1/s]
    omega_n: float = 2.0 * math.pi * 10.0  #: [rad/s] open-loop field tracking
    zeta: float = 0.9
    pos: float = 0.0  #: [turns]
    vel: float = 0.0  #: [turns/s]

    @property
    def j_turn(self) -> float:
        """Inertia in N·m per turn/s²."""
        return self.inertia_kg_m2 * 2.0 * math.pi

    def step(self, dt: float, torque_nm: float, loaded: bool) -> None:
        """Integrate ``dt`` seconds under the motor torque ``torque_nm`` (semi-implicit)."""
        load = self.load_torque_nm if loaded else 0.0
        acc = (torque_nm - load) / self.j_turn - self.friction_per_s * self.vel
        self.vel += acc * dt
        self.pos += self.vel * dt

    def follow(self, target: float, target_vel: float, limit_nm: float) -> float:
        """Torque that makes the rotor follow the open-loop field at ``target`` [turns]."""
        acc = self.omega_n**2 * (target - self.pos) + 2.0 * self.zeta * self.omega_n * (
            target_vel - self.vel
        )
        torque = self.j_turn * (acc + self.friction_per_s * self.vel) + self.load_torque_nm
        return min(max(torque, -limit_nm), limit_nm)
