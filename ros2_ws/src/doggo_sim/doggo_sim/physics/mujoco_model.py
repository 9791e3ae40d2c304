"""The robot and the bench as MJCF, written from the same parameters as the URDF.

:func:`scene_mjcf` turns :class:`~doggo_sim.physics.robot_model.RobotParams` and
:class:`~doggo_sim.physics.robot_model.BenchParams` into one MuJoCo model: the same trunk box,
the same link rods (:func:`~doggo_sim.physics.robot_model.rod_inertia`, the rotor's reflected
inertia included), the same joint frames and axes, the five-bar legs closed at the foot by
``connect`` equalities between two sites, and the bench's z / pitch / roll chain.  What differs
from the URDF is only how each engine is told a physical fact; each mapping is written down
in docs/simulation.md ("MuJoCo") and tested in test/test_engine_mujoco_model.py:

* foot contact: the rubber's force-level stiffness K [N/m] and damping C [N s/m] become a
  negative ``solref`` on explicit foot / platform contact pairs (:func:`foot_solref`);
* friction: PyBullet multiplies the two bodies' coefficients (0.9 x 0.9); the pairs are given
  that product;
* the bench's stiff drive motors: the platform joints carry a large armature and the world sets
  their position and velocity along the profile every physics step.
"""

from __future__ import annotations

from dataclasses import dataclass

from doggo_policy import contract
from doggo_sim.physics.robot_model import BenchParams, RobotParams, rod_inertia

#: Generalised inertia [kg, kg m^2] standing for the bench's stiff drives: the robot's ~50 N
#: (and its moments) accelerate the platform joints by < 1e-4 m/s^2 between the world's
#: per-step settings of their position and velocity.
BENCH_ARMATURE = 1.0e6
#: The foot closures are pins meant rigid: MuJoCo's stiffest stable reference (time constant
#: two physics steps, critically damped) and impedance near 1 (the residual, static opening
#: is (1 - d) a tau^2: well under 0.1 mm at the legs' loads).
CLOSURE_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)
#: Constraint solver iterations and the elliptic cones' friction-to-normal impedance ratio
#: (large: the frictional rows stay hard, as PyBullet's velocity-level friction is).
SOLVER_ITERATIONS = 50
IMPRATIO = 100.0


@dataclass(frozen=True)
class ContactMapping:
    """MuJoCo's ``solref`` / ``solimp`` for a force-level spring-damper contact."""

    solref: tuple[float, float]  #: (-s0, -s1): MuJoCo's mass-normalised stiffness, damping
    impedance: float  #: d, held constant (solimp dmin = dmax = d)

    @property
    def solimp(self) -> tuple[float, float, float, float, float]:
        return (self.impedance, self.impedance, 0.001, 0.5, 2.0)


def foot_solref(
    stiffness: float, damping: float, inv_weight: float, physics_dt: float
) -> ContactMapping:
    """A contact of force-level stiffness K [N/m] and damping C [N s/m] in MuJoCo's terms.

    MuJoCo's soft constraint (impedance d held constant, negative solref (-s0, -s1)) gives the
    normal force f = -(s0 r + s1 v) / A - d a0 / A, with A the constraint's inverse mass
    (``inv_weight``, MuJoCo's diagonal approximation) and a0 the unconstrained acceleration.
    At rest that is a spring of K = s0 / ((1 - d) A) and a damper of C = s1 / ((1 - d) A),
    so s0 = K (1 - d) A and s1 = C (1 - d) A.  The constraint's own mode has sqrt(s0) rad/s:
    d is the smallest impedance (closest to a pure penalty spring) that keeps it within
    MuJoCo's rule of a time constant of at least two physics steps, s0 <= 1 / (2 dt)^2,
    and at least 0.01.  The mode is damped at least critically (MuJoCo's default damping
    ratio 1): the rubber's C, mapped, is far below that at a 5 ms step (the foot's own mode on
    27 kN/m, ~500 rad/s, is beyond the step), and a lighter damped mode rings in a 25 Hz
    limit cycle with the joints' cascade.  The static stiffness K stays exact.
    """
    if not (stiffness > 0 and damping >= 0 and inv_weight > 0 and physics_dt > 0):
        raise ValueError("contact stiffness, inverse mass and step must be > 0, damping >= 0")
    s0_max = 1.0 / (2.0 * physics_dt) ** 2
    one_minus_d = min(0.99, s0_max / (stiffness * inv_weight))
    s0 = stiffness * one_minus_d * inv_weight
    s1 = max(damping * one_minus_d * inv_weight, 2.0 * s0**0.5)
    return ContactMapping(solref=(-s0, -s1), impedance=1.0 - one_minus_d)


def friction_solref(physics_dt: float) -> tuple[float, float]:
    """The feet's frictional rows: MuJoCo's hardest stable reference (time constant two
    physics steps, critically damped), so that a foot's slip dies within about a step, as
    PyBullet's velocity-level friction removes it (the normal rows' damping would let it
    creep for 0.1 s)."""
    return (2.0 * physics_dt, 1.0)


def _v(xs: tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{x:.9g}" for x in xs)


def _inertial(mass: float, pos: tuple[float, float, float], diag: tuple[float, ...]) -> str:
    return f'<inertial pos="{_v(pos)}" mass="{mass:.9g}" diaginertia="{_v(diag)}"/>'


def _leg_xml(p: RobotParams, leg: str) -> list[str]:
    """Both motor chains of one leg (upper link, knee, lower link, foot site)."""
    reflected = p.rotor_inertia_kgm2 * p.gear_ratio**2
    lo, hi = contract.JOINT_LOWER_RAD[0], contract.JOINT_UPPER_RAD[0]
    parts = []
    for motor, sign in (("alpha", 1.0), ("beta", -1.0)):
        joint = f"{leg}_{motor}"
        up_len, low_len = sign * p.upper_link_m, p.lower_link_m
        up_i = rod_inertia(up_len, p.upper_mass_kg, p.link_radius_m, reflected)
        low_i = rod_inertia(low_len, p.lower_mass_kg, p.link_radius_m, 0.0)
        foot = (
            f'<geom name="{leg}_foot" type="sphere" size="{p.foot_radius_m:.9g}" '
            f'pos="{low_len:.9g} 0 0" contype="0" conaffinity="0"/>'
            if motor == "alpha"
            else ""
        )
        parts.append(
            f'<body name="{joint}_upper" pos="{_v(p.hip_position(leg))}">'
            f'<joint name="{joint}" type="hinge" axis="0 -1 0" range="{lo} {hi}"/>'
            + _inertial(p.upper_mass_kg, (up_len / 2.0, 0.0, 0.0), up_i)
            + f'<body name="{joint}_lower" pos="{up_len:.9g} 0 0">'
            f'<joint name="{joint}_knee" type="hinge" axis="0 -1 0"/>'
            + _inertial(p.lower_mass_kg, (low_len / 2.0, 0.0, 0.0), low_i)
            + f'<site name="{joint}_foot" pos="{low_len:.9g} 0 0"/>'
            + foot
            + "</body></body>"
        )
    return parts


def _robot_xml(p: RobotParams) -> str:
    sx, sy, sz = p.trunk_size_m
    m = p.trunk_mass_kg
    diag = trunk_box_inertia(m, p.trunk_size_m)
    legs = [x for leg in contract.LEG_NAMES for x in _leg_xml(p, leg)]
    return (
        '<body name="base_link" pos="0 0 1"><freejoint name="trunk"/>'
        + _inertial(m, (0.0, 0.0, 0.0), diag)
        + f'<geom name="trunk" type="box" size="{_v((sx / 2, sy / 2, sz / 2))}" '
        'contype="0" conaffinity="0"/>' + "".join(legs) + "</body>"
    )


def _bench_xml(b: BenchParams) -> str:
    sx, sy, sz = b.platform_size_m
    m = b.platform_mass_kg
    diag = trunk_box_inertia(m, b.platform_size_m)
    tiny = _inertial(0.05, (0.0, 0.0, 0.0), (1e-4, 1e-4, 1e-4))
    arm = f'armature="{BENCH_ARMATURE:.9g}"'
    return (
        f'<body name="bench_lift" pos="0 0 {b.pivot_height_m:.9g}">{tiny}'
        f'<joint name="bench_z" type="slide" axis="0 0 1" range="-0.3 0.3" {arm}/>'
        f'<body name="bench_pitch">{tiny}'
        f'<joint name="bench_pitch_joint" type="hinge" axis="0 1 0" range="-1.4 1.4" {arm}/>'
        '<body name="platform">'
        f'<joint name="bench_roll_joint" type="hinge" axis="1 0 0" range="-1.4 1.4" {arm}/>'
        + _inertial(m, (0.0, 0.0, 0.0), diag)
        + f'<geom name="platform" type="box" size="{_v((sx / 2, sy / 2, sz / 2))}" '
        'contype="0" conaffinity="0"/></body></body></body>'
    )


def _contacts_xml(p: RobotParams, b: BenchParams, physics_dt: float) -> str:
    """Explicit pairs: the four feet (solref set by the world, :func:`foot_solref`) and the
    trunk on the platform (MuJoCo's default contact: PyBullet's is rigid there too)."""
    mu = p.foot_friction * b.friction
    pairs = [
        f'<pair name="{leg}_foot" geom1="{leg}_foot" geom2="platform" condim="3" '
        f'friction="{mu:.9g} {mu:.9g} 0 0 0" solreffriction="{_v(friction_solref(physics_dt))}"/>'
        for leg in contract.LEG_NAMES
    ]
    pairs.append(
        f'<pair name="trunk" geom1="trunk" geom2="platform" condim="3" '
        f'friction="{b.friction**2:.9g} {b.friction**2:.9g} 0 0 0"/>'
    )
    return "<contact>" + "".join(pairs) + "</contact>"


def _closures_xml(physics_dt: float) -> str:
    ref = f'solref="{2.0 * physics_dt:.9g} 1" solimp="{_v(CLOSURE_SOLIMP)}"'
    return (
        "<equality>"
        + "".join(
            f'<connect name="{leg}_closure" site1="{leg}_alpha_foot" site2="{leg}_beta_foot" {ref}/>'
            for leg in contract.LEG_NAMES
        )
        + "</equality>"
    )


def scene_mjcf(robot: RobotParams, bench: BenchParams, physics_dt: float) -> str:
    """MJCF text of the bench and the robot above it (feet's solref: the world sets it)."""
    if not physics_dt > 0:
        raise ValueError(f"physics_dt must be > 0, got {physics_dt}")
    return "\n".join(
        [
            '<mujoco model="doggo_bench">',
            '<compiler angle="radian" autolimits="true"/>',
            f'<option timestep="{physics_dt:.9g}" gravity="0 0 -9.81" cone="elliptic" '
            f'impratio="{IMPRATIO:.9g}" solver="Newton" iterations="{SOLVER_ITERATIONS}" '
            'integrator="Euler"/>',
            "<worldbody>",
            _bench_xml(bench),
            _robot_xml(robot),
            "</worldbody>",
            _contacts_xml(robot, bench, physics_dt),
            _closures_xml(physics_dt),
            "</mujoco>",
        ]
    )


def trunk_box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, ...]:
    """Principal inertias [kg m^2] of a uniform box (the trunk, the platform)."""
    sx, sy, sz = size
    return (
        mass * (sy * sy + sz * sz) / 12.0,
        mass * (sx * sx + sz * sz) / 12.0,
        mass * (sx * sx + sy * sy) / 12.0,
    )
