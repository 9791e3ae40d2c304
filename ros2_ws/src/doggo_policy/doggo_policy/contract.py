"""The robot contract: the one source of truth shared by sim, policy and hardware.

Pure Python on purpose (no numpy, torch or rclpy at import) so that every package, the
firmware-constant checks and the docs can read it.  Nothing else in the project may restate
these values; import them from here.

Conventions (REP-103 / REP-145): SI units, trunk frame x forward, y left, z up.

Joint angle convention.  Each leg is a planar five-bar in the trunk's x-z plane with two
coaxial upper links driven by two motors.  A joint angle is the link-side angle of one upper
link, positive about the trunk's **-y** axis (the foot of a straight leg moves forward), with
zero when the upper links are horizontal (the power-on calibration pose of the real robot):
link ``alpha`` then points forward, link ``beta`` backward.  In the firmware's leg coordinates
(Nate711/Doggo firmware, src/position_control.cpp; docs/hardware.md): ``alpha = m_alpha + pi/2``, ``beta = m_beta - pi/2``,
``theta = (alpha + beta) / 2``, ``gamma = (alpha - beta) / 2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy only where an array helper is called (the module stays pure)
    import numpy as np

CONTRACT_VERSION = "1.1.0"  #: 1.1: phi 0.35 -> 0.5 rad

# --------------------------------------------------------------------------------------------
# Joints
# --------------------------------------------------------------------------------------------
#: Legs in Doggo's order (leg0..leg3); one ODrive per leg.
LEG_NAMES: tuple[str, ...] = ("front_left", "back_left", "back_right", "front_right")
#: The two motors of a leg: ODrive axis0 drives ``alpha``, axis1 drives ``beta`` by default.
MOTOR_NAMES: tuple[str, ...] = ("alpha", "beta")
#: The 8 actuated joints in contract order (leg-major).
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{motor}" for leg in LEG_NAMES for motor in MOTOR_NAMES)
NUM_JOINTS = len(JOINT_NAMES)
#: Sign of each leg's lateral (y) position in the trunk frame (+1 left).
LEG_SIDE: dict[str, int] = {"front_left": 1, "back_left": 1, "back_right": -1, "front_right": -1}
#: Sign of each leg's fore-aft (x) position in the trunk frame (+1 front).
LEG_END: dict[str, int] = {"front_left": 1, "back_left": -1, "back_right": -1, "front_right": 1}

# --------------------------------------------------------------------------------------------
# Robot constants (Nate711/Doggo firmware, src/position_control.cpp; docs/hardware.md)
# --------------------------------------------------------------------------------------------
UPPER_LINK_M = 0.09  #: L1, hip to knee
LOWER_LINK_M = 0.162  #: L2, knee to foot
GEAR_RATIO = 3.0  #: belt reduction, motor turns per link turn
MOTOR_KV_RPM_PER_V = 340.0  #: T-motor MN5212
#: Motor-side torque constant [N·m/A]: the paper's t = 8.27·I/KV.
MOTOR_TORQUE_CONSTANT_NM_PER_A = 8.27 / MOTOR_KV_RPM_PER_V
#: ODrive current limit used by Doggo's setup script [A] (the Teensy raises it to 50 A).
MOTOR_CURRENT_LIMIT_A = 40.0
#: Link-side torque limit [N·m] = gear ratio × torque constant × current limit.
JOINT_TORQUE_LIMIT_NM = GEAR_RATIO * MOTOR_TORQUE_CONSTANT_NM_PER_A * MOTOR_CURRENT_LIMIT_A

# --------------------------------------------------------------------------------------------
# Actions (paper Eq. 3, extended with a nominal offset)
# --------------------------------------------------------------------------------------------
#: Neutral stand: theta = 0, gamma = 1.41 rad (foot about 0.15 m below the hip).
NOMINAL_GAMMA_RAD = 1.41
_NOMINAL_M = NOMINAL_GAMMA_RAD - math.pi / 2.0  # m_alpha = theta + gamma - pi/2
#: Initial / nominal joint positions [rad] in contract order; also the CG group's held pose.
NOMINAL_POSITIONS: tuple[float, ...] = tuple(
    _NOMINAL_M if motor == "alpha" else -_NOMINAL_M for _ in LEG_NAMES for motor in MOTOR_NAMES
)
#: phi of Eq. 3 [rad]: a policy action a in [-1, 1] maps to target = nominal + phi * a
#: (0.5: LEVEL keeps its tilt under 2 deg to 22.8 deg of bench tilt; at 0.35 only to 17.1).
ACTION_SCALE_RAD: tuple[float, ...] = (0.5,) * NUM_JOINTS
#: Hard joint limits [rad] every command is clamped to (keeps the five-bar valid:
#: gamma stays inside (0.37, 2.77) rad, the leg between 0.075 and 0.243 m).
JOINT_LOWER_RAD: tuple[float, ...] = (-1.2,) * NUM_JOINTS
JOINT_UPPER_RAD: tuple[float, ...] = (1.2,) * NUM_JOINTS
#: Joint speed bound used by safety checks [rad/s].
JOINT_VELOCITY_LIMIT_RAD_S = 40.0

# --------------------------------------------------------------------------------------------
# Observations (paper Section 2.1.1): 28 numbers
# --------------------------------------------------------------------------------------------
QUATERNION_FIELDS: tuple[str, ...] = ("x", "y", "z", "w")
OBSERVATION_NAMES: tuple[str, ...] = (
    tuple(f"position/{j}" for j in JOINT_NAMES)
    + tuple(f"velocity/{j}" for j in JOINT_NAMES)
    + tuple(f"effort/{j}" for j in JOINT_NAMES)
    + tuple(f"orientation/{c}" for c in QUATERNION_FIELDS)
)
OBSERVATION_SIZE = len(OBSERVATION_NAMES)
OBS_POSITION = slice(0, 8)  #: joint positions [rad]
OBS_VELOCITY = slice(8, 16)  #: joint velocities [rad/s]
OBS_EFFORT = slice(16, 24)  #: link-side joint torques [N·m]
OBS_QUATERNION = slice(24, 28)  #: trunk orientation in the world, x, y, z, w
ACTION_SIZE = NUM_JOINTS

# --------------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------------
CONTROL_RATE_HZ = 100.0  #: Doggo's own setpoint rate
CONTROL_PERIOD_S = 1.0 / CONTROL_RATE_HZ
#: Inputs older than this many control periods are stale.
STALE_AFTER_PERIODS = 5

# --------------------------------------------------------------------------------------------
# Topics (standard messages only)
# --------------------------------------------------------------------------------------------
IMU_FRAME_ID = "imu_link"
BENCH_IMU_FRAME_ID = "bench_imu_link"
BASE_FRAME_ID = "base_link"
BENCH_ACTUATOR_NAMES: tuple[str, ...] = ("bench_actuator_0", "bench_actuator_1", "bench_actuator_2")


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract."""

    name: str
    msg_type: str  #: ROS interface name, e.g. ``sensor_msgs/msg/Imu``
    sim_publisher: str
    rig_publisher: str
    units: str


TOPICS: dict[str, TopicSpec] = {
    "imu": TopicSpec(
        "/imu/data",
        "sensor_msgs/msg/Imu",
        "doggo_sim sim_node",
        "doggo_hw imu_node",
        "orientation quaternion x,y,z,w (world ENU, yaw free); rad/s; m/s^2",
    ),
    "imu_raw": TopicSpec(
        "/imu/data_raw",
        "sensor_msgs/msg/Imu",
        "-",
        "doggo_hw imu_node",
        "rad/s; m/s^2; orientation covariance[0] = -1",
    ),
    "imu_mag": TopicSpec(
        "/imu/mag", "sensor_msgs/msg/MagneticField", "-", "doggo_hw imu_node", "T"
    ),
    "joint_states": TopicSpec(
        "/joint_states",
        "sensor_msgs/msg/JointState",
        "doggo_sim sim_node",
        "doggo_hw odrive_node",
        "rad; rad/s; N·m link side",
    ),
    "joint_commands": TopicSpec(
        "/joint_commands",
        "sensor_msgs/msg/JointState",
        "doggo_policy balance",
        "doggo_policy balance",
        "position targets rad, by name",
    ),
    "bench_imu": TopicSpec(
        "/bench/imu",
        "sensor_msgs/msg/Imu",
        "doggo_sim sim_node",
        "bench_driver bench_node",
        "platform orientation x,y,z,w; rad/s; m/s^2",
    ),
    "bench_joint_states": TopicSpec(
        "/bench/joint_states",
        "sensor_msgs/msg/JointState",
        "doggo_sim sim_node",
        "bench_driver bench_node",
        "actuator heights m; m/s",
    ),
    "tilt_robot": TopicSpec(
        "/balance/tilt_robot",
        "std_msgs/msg/Float64",
        "doggo_policy tilt_monitor",
        "doggo_policy tilt_monitor",
        "theta_z of the trunk, rad (Eq. 5-8)",
    ),
    "tilt_bench": TopicSpec(
        "/balance/tilt_bench",
        "std_msgs/msg/Float64",
        "doggo_policy tilt_monitor",
        "doggo_policy tilt_monitor",
        "theta_z of the platform, rad",
    ),
    "eta_pf": TopicSpec(
        "/balance/eta_pf",
        "std_msgs/msg/Float64",
        "doggo_policy tilt_monitor",
        "doggo_policy tilt_monitor",
        "running mean-based eta_PF, fraction (Eq. 11)",
    ),
    "clock": TopicSpec("/clock", "rosgraph_msgs/msg/Clock", "doggo_sim sim_node", "-", "s"),
    "diagnostics": TopicSpec(
        "/diagnostics",
        "diagnostic_msgs/msg/DiagnosticArray",
        "every node",
        "every node",
        "-",
    ),
}

#: The rig's state topics (std_msgs/msg/Bool, transient local, republished every second):
#: not in :data:`TOPICS`, which lists the measurement and command topics of the table above.
#: ``balance`` publishes true while it runs the policy (not in safe hold); the hardware nodes
#: publish whether they are ready (every ODrive board armed; the IMU's gyro bias estimated).
RUNNING_TOPIC = "/balance/running"
ODRIVE_READY_TOPIC = "/odrive_node/ready"
IMU_READY_TOPIC = "/imu_node/ready"
#: The rig's software stop (std_msgs/Bool, reliable, volatile, so ``ros2 topic pub`` reaches
#: it): true stops the bench and makes every armed ODrive board hold its measured pose,
#: ignoring commands; false releases (the boards ramp back to the commands, the bench waits
#: for ``~/start``).
STOP_TOPIC = "/rig/stop"


def topic(key: str) -> str:
    """Return the topic name for a contract key such as ``"imu"``."""
    return TOPICS[key].name


def joint_index(name: str) -> int:
    """Return the contract index of a joint name (ValueError if unknown)."""
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown joint {name!r}; contract joints are {JOINT_NAMES}") from None


def clamp_joint_targets(targets: list[float] | tuple[float, ...]) -> list[float]:
    """Clamp 8 joint targets to the contract limits; non-finite entries become nominal."""
    if len(targets) != NUM_JOINTS:
        raise ValueError(f"expected {NUM_JOINTS} joint targets, got {len(targets)}")
    out = []
    for i, value in enumerate(targets):
        v = float(value)
        if not math.isfinite(v):
            v = NOMINAL_POSITIONS[i]
        out.append(min(max(v, JOINT_LOWER_RAD[i]), JOINT_UPPER_RAD[i]))
    return out


def action_to_targets(action: list[float] | tuple[float, ...]) -> list[float]:
    """Map a policy action in [-1, 1]^8 to absolute joint targets [rad] (Eq. 3 + offset)."""
    if len(action) != NUM_JOINTS:
        raise ValueError(f"expected {NUM_JOINTS} actions, got {len(action)}")
    return clamp_joint_targets(
        [NOMINAL_POSITIONS[i] + ACTION_SCALE_RAD[i] * float(a) for i, a in enumerate(action)]
    )


@cache
def _arrays() -> tuple[np.ndarray, np.ndarray]:
    import numpy as np

    nominal, scale = np.array(NOMINAL_POSITIONS), np.array(ACTION_SCALE_RAD)
    nominal.flags.writeable = scale.flags.writeable = False
    return nominal, scale


def nominal_array() -> np.ndarray:
    """The nominal pose ``NOMINAL_POSITIONS`` as a new (writable) float64 array [rad]."""
    return _arrays()[0].copy()


def actions_to_targets(actions: np.ndarray) -> np.ndarray:
    """Policy actions (``[-1, 1]``, ``(..., 8)``) to joint targets [rad], not clamped.

    The array form of :func:`action_to_targets` for the sim's hot paths, which clamp to the
    joint limits where the targets are applied.
    """
    nominal, scale = _arrays()
    return nominal + scale * actions


def targets_to_actions(targets: np.ndarray) -> np.ndarray:
    """Joint targets [rad] to the policy actions that command them, clipped to ``[-1, 1]``."""
    import numpy as np

    nominal, scale = _arrays()
    return np.clip((np.asarray(targets, dtype=float) - nominal) / scale, -1.0, 1.0)


def metadata() -> dict[str, object]:
    """The contract as a JSON-able dict (embedded in policy files and compared on load)."""
    return {
        "contract_version": CONTRACT_VERSION,
        "joint_names": list(JOINT_NAMES),
        "observation_names": list(OBSERVATION_NAMES),
        "control_rate_hz": CONTROL_RATE_HZ,
        "nominal_positions": list(NOMINAL_POSITIONS),
        "action_scale_rad": list(ACTION_SCALE_RAD),
        "joint_lower_rad": list(JOINT_LOWER_RAD),
        "joint_upper_rad": list(JOINT_UPPER_RAD),
    }
