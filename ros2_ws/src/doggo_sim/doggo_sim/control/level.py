"""Model-based baseline LEVEL: trunk roll / pitch feedback through the five-bar kinematics.

The conventional controller the paper argues against.  Each control period it reads the trunk
attitude from the observation's quaternion, computes for every hip its height error relative to
a level trunk, ``e_i = -x_i sin(pitch) + y_i sin(roll) cos(pitch)`` (hip at ``(x_i, y_i)`` in
the trunk frame), and drives the leg lengths with a PI law so that high hips come down and low
hips go up: ``L_i = L0 - kp e_i - ki sum(e_i) dt``, bounded to the usable leg range.  Inverse
kinematics of the five-bar turns the foot point ``(0, -L_i)`` into the two joint targets.
The gains are tuned per observation delay by a grid search at the training condition
(``bench/tune_level.py --latency-steps N``): kp in {0.25, 0.5, 1, 2, 4, 8} x ki in
{2, 4, 8, 16, 32}, delta = 100 deg/s, epsilon = 90 deg, 15 s runs on tuning seeds 101 and 102
(the report evaluates seed 0), ranked by mean eta_PF, falls excluded.  Results on the sim
anchored to the rig's ODrive cascade (docs/actuator.md), with contract 1.1.0's command range
(phi 0.5 rad): no delay kp 4, ki 16 (88.7 %); 1 period kp 1, ki 8 (77.1 %); 2 periods kp 0.5,
ki 8 (75.8 %); 3 periods kp 0.25, ki 8 (75.5 %), the same gains as with phi 0.35.  Higher
gains fall as soon as there is delay: the legs' rocking mode is lightly damped, and the
integral term, which does the levelling, adds phase lag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from doggo_policy import contract
from doggo_policy.kinematics import foot_position, inverse_kinematics
from doggo_policy.orientation import to_rpy
from doggo_sim.physics.robot_model import RobotParams


@dataclass(frozen=True)
class LevelGains:
    """PI gains of LEVEL (metres of leg length per metre of hip height error)."""

    kp: float = 4.0  #: tuned without delay, see the module docstring
    ki: float = 16.0
    min_length_m: float = 0.10
    max_length_m: float = 0.20


#: LEVEL's gains tuned for each observation delay [control periods] (module docstring).
LEVEL_GAINS_BY_LATENCY: dict[int, LevelGains] = {
    0: LevelGains(kp=4.0, ki=16.0),
    1: LevelGains(kp=1.0, ki=8.0),
    2: LevelGains(kp=0.5, ki=8.0),
    3: LevelGains(kp=0.25, ki=8.0),
}


def level_gains_for(latency_steps: int) -> LevelGains:
    """The tuned gains for a delay (the longest tuned one beyond the table)."""
    return LEVEL_GAINS_BY_LATENCY[min(max(0, latency_steps), max(LEVEL_GAINS_BY_LATENCY))]


class LevelController:
    """obs (28) -> joint targets (8) with trunk-levelling PI feedback."""

    def __init__(
        self,
        gains: LevelGains | None = None,
        robot: RobotParams | None = None,
        dt: float = contract.CONTROL_PERIOD_S,
    ) -> None:
        self.gains = gains or LevelGains()
        robot = robot or RobotParams()
        self.hips = [robot.hip_position(leg)[:2] for leg in contract.LEG_NAMES]
        m = contract.NOMINAL_POSITIONS
        self.l0 = -foot_position(m[0], m[1])[1]
        self.dt = dt
        self.integral = np.zeros(len(contract.LEG_NAMES))

    def reset(self) -> None:
        """Forget the integral state."""
        self.integral[:] = 0.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        roll, pitch, _ = to_rpy(obs[contract.OBS_QUATERNION])
        g = self.gains
        targets = np.empty(contract.NUM_JOINTS)
        for i, (x, y) in enumerate(self.hips):
            err = -x * math.sin(pitch) + y * math.sin(roll) * math.cos(pitch)
            self.integral[i] += err * self.dt
            length = self.l0 - g.kp * err - g.ki * self.integral[i]
            if not g.min_length_m <= length <= g.max_length_m:
                length = min(g.max_length_m, max(g.min_length_m, length))
                self.integral[i] -= err * self.dt  # anti-windup
            ma, mb = inverse_kinematics(0.0, -length)
            targets[2 * i] = ma
            targets[2 * i + 1] = mb
        return np.clip(targets, contract.JOINT_LOWER_RAD, contract.JOINT_UPPER_RAD)
