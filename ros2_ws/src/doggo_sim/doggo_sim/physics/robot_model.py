"""The simulated Stanford Doggo and bench, written as URDF from documented parameters.

No public 3-D model of Doggo exists, so this module is the model.  Per leg (a planar five-bar
in the trunk's x-z plane): two coaxial upper links (L1) driven by the two motors, two lower
links (L2) on passive knees, closed at the foot by a point-to-point constraint created in
:mod:`doggo_sim.physics.world` (as bullet3's Minitaur closes its legs).  Only the foot sphere and the
trunk collide.  Joint zero is the contract's: upper links horizontal, ``alpha`` forward,
``beta`` backward, axes along the trunk's -y so a positive angle moves a straight leg's foot
forward.

Dimensions (documented choices where no public source gives the fact):

* trunk: uniform box 0.42 x 0.16 x 0.128 m (the author's planar model), 4.16 kg: the real
  Doggo's "a little under 5 kg" taken as 4.8 kg, less the 0.64 kg of the eight links modelled
  apart (the paper's simulated robot, 3 kg, is ``PAPER_TRUNK_MASS_KG``);
* hips at x = +-0.175 m (the same planar model) and y = +-0.11 m (legs outside the trunk);
* upper links 0.05 kg, lower links 0.03 kg (thin aluminium / carbon rods), rod inertias;
* each upper link also carries the motor rotor's reflected inertia, I_rotor x 3^2, with
  I_rotor = 6e-5 kg m^2 (an MN5212-sized outrunner rotor, ~100 g at ~25 mm);
* foot: rubber sphere r = 0.012 m, lateral friction 0.9, rolling/spinning friction small.

The bench is a second multibody: a fixed base, a prismatic z joint, a pitch (y) then roll (x)
revolute, and the platform, exactly the z / roll / pitch chain of
:func:`bench_driver.profiles.platform_pose` (R = Ry(pitch) Rx(roll)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from doggo_policy import contract

#: The paper's simulated trunk mass [kg] (Section 2).
PAPER_TRUNK_MASS_KG = 3.0
#: The rig-facing model's trunk mass [kg]: 4.8 kg of robot (the real Doggo is a little under
#: 5 kg) less the links' 8 x 0.05 + 8 x 0.03 kg.  Motors, boards and battery sit in the trunk.
REAL_TRUNK_MASS_KG = 4.16


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the simulated robot (SI units)."""

    trunk_size_m: tuple[float, float, float] = (0.42, 0.16, 0.128)
    trunk_mass_kg: float = REAL_TRUNK_MASS_KG
    hip_x_m: float = 0.175
    hip_y_m: float = 0.11
    upper_link_m: float = contract.UPPER_LINK_M
    lower_link_m: float = contract.LOWER_LINK_M
    upper_mass_kg: float = 0.05
    lower_mass_kg: float = 0.03
    link_radius_m: float = 0.008
    rotor_inertia_kgm2: float = 6e-5
    gear_ratio: float = contract.GEAR_RATIO
    foot_radius_m: float = 0.012
    foot_friction: float = 0.9
    #: Rubber foot on the platform (Hertz contact of a 12 mm rubber sphere, Shore ~60A,
    #: E ~ 3.6 MPa, at a quarter of 4.8 kg: docs/actuator.md).
    foot_contact_stiffness_n_per_m: float | None = 27000.0  #: None: rigid contact
    foot_contact_damping_n_s_per_m: float | None = 27.0

    def hip_position(self, leg: str) -> tuple[float, float, float]:
        """Hip point of a leg in the trunk frame [m]."""
        return (contract.LEG_END[leg] * self.hip_x_m, contract.LEG_SIDE[leg] * self.hip_y_m, 0.0)


@dataclass(frozen=True)
class BenchParams:
    """Physical parameters of the simulated bench platform."""

    platform_size_m: tuple[float, float, float] = (0.8, 0.8, 0.02)
    platform_mass_kg: float = 2.0
    pivot_height_m: float = 0.25  #: height of the roll/pitch pivot at mid stroke
    friction: float = 0.9
    #: Stroke limit of the simulated bench [m]: the paper's simulated boundary tests (Figs.
    #: 11-12) tilt it until the robot falls (33 deg at 1 deg/s), beyond the rig's switches.
    #: 0.2 m lets the 0.25 m-radius platform pass 38 deg about every axis (42.7 about x).
    stroke_limit_m: float = 0.2


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (
        m * (sy * sy + sz * sz) / 12.0,
        m * (sx * sx + sz * sz) / 12.0,
        m * (sx * sx + sy * sy) / 12.0,
    )


def _inertial(m: float, xyz: tuple[float, float, float], ixx: float, iyy: float, izz: float) -> str:
    return (
        f'<inertial><origin xyz="{xyz[0]:.6f} {xyz[1]:.6f} {xyz[2]:.6f}"/>'
        f'<mass value="{m:.6f}"/>'
        f'<inertia ixx="{ixx:.3e}" ixy="0" ixz="0" iyy="{iyy:.3e}" iyz="0" izz="{izz:.3e}"/>'
        "</inertial>"
    )


def rod_inertia(
    length: float, mass: float, radius: float, extra_iyy: float
) -> tuple[float, float, float]:
    """Principal inertias (ixx, iyy, izz) [kg m^2] of a link rod along x about its centre,
    ``extra_iyy`` (the rotor's reflected inertia) added about the joint (y) axis."""
    i_long = mass * radius * radius / 2.0
    i_trans = mass * (3 * radius * radius + length * length) / 12.0
    # The rotor's reflected inertia acts about the joint (y) axis; spread half of it onto x and
    # z as well so the tensor keeps the triangle inequality PyBullet checks.
    iyy = i_trans + extra_iyy
    return max(i_long, iyy / 2.0 + 1e-9), iyy, max(i_trans, iyy / 2.0 + 1e-9)


def _rod_link(name: str, length: float, mass: float, radius: float, extra_iyy: float) -> str:
    """A rod along the link frame's +x (or -x for negative length)."""
    cx = length / 2.0
    box = f'<box size="{abs(length):.5f} {2 * radius:.5f} {2 * radius:.5f}"/>'
    visual = f'<visual><origin xyz="{cx:.5f} 0 0"/><geometry>{box}</geometry></visual>'
    ixx, iyy, izz = rod_inertia(length, mass, radius, extra_iyy)
    return (
        f'<link name="{name}">'
        + _inertial(mass, (cx, 0.0, 0.0), ixx, iyy, izz)
        + visual
        + "</link>"
    )


def robot_urdf(p: RobotParams | None = None) -> str:
    """URDF text of the robot."""
    p = p or RobotParams()
    sx, sy, sz = p.trunk_size_m
    ixx, iyy, izz = _box_inertia(p.trunk_mass_kg, sx, sy, sz)
    box = f'<box size="{sx} {sy} {sz}"/>'
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="doggo">',
        '<link name="base_link">'
        + _inertial(p.trunk_mass_kg, (0.0, 0.0, 0.0), ixx, iyy, izz)
        + f"<visual><geometry>{box}</geometry></visual>"
        + f"<collision><geometry>{box}</geometry></collision>"
        + "</link>",
    ]
    reflected = p.rotor_inertia_kgm2 * p.gear_ratio**2
    lim = f'<limit lower="{contract.JOINT_LOWER_RAD[0]}" upper="{contract.JOINT_UPPER_RAD[0]}"'
    lim += f' effort="{contract.JOINT_TORQUE_LIMIT_NM:.4f}" velocity="{contract.JOINT_VELOCITY_LIMIT_RAD_S}"/>'
    for leg in contract.LEG_NAMES:
        hx, hy, hz = p.hip_position(leg)
        for motor, sign in (("alpha", 1.0), ("beta", -1.0)):
            joint = f"{leg}_{motor}"
            upper = f"{joint}_upper"
            lower = f"{joint}_lower"
            parts.append(
                _rod_link(upper, sign * p.upper_link_m, p.upper_mass_kg, p.link_radius_m, reflected)
            )
            parts.append(
                f'<joint name="{joint}" type="revolute"><parent link="base_link"/>'
                f'<child link="{upper}"/><origin xyz="{hx} {hy} {hz}"/>'
                f'<axis xyz="0 -1 0"/>{lim}</joint>'
            )
            lower_xml = _rod_link(lower, p.lower_link_m, p.lower_mass_kg, p.link_radius_m, 0.0)
            if motor == "alpha":
                foot = f'<sphere radius="{p.foot_radius_m}"/>'
                lower_xml = lower_xml.replace(
                    "</link>",
                    f'<collision><origin xyz="{p.lower_link_m} 0 0"/><geometry>{foot}</geometry>'
                    "</collision></link>",
                )
            parts.append(lower_xml)
            parts.append(
                f'<joint name="{joint}_knee" type="continuous"><parent link="{upper}"/>'
                f'<child link="{lower}"/><origin xyz="{sign * p.upper_link_m} 0 0"/>'
                '<axis xyz="0 -1 0"/></joint>'
            )
    parts.append("</robot>")
    return "\n".join(parts)


def bench_urdf(p: BenchParams | None = None) -> str:
    """URDF text of the bench: z prismatic, pitch, roll, platform."""
    p = p or BenchParams()
    sx, sy, sz = p.platform_size_m
    ixx, iyy, izz = _box_inertia(p.platform_mass_kg, sx, sy, sz)
    tiny = _inertial(0.05, (0, 0, 0), 1e-4, 1e-4, 1e-4)
    box = f'<box size="{sx} {sy} {sz}"/>'
    return "\n".join(
        [
            '<?xml version="1.0"?>',
            '<robot name="bench">',
            f'<link name="bench_base">{tiny}</link>',
            f'<link name="bench_lift">{tiny}</link>',
            f'<link name="bench_pitch">{tiny}</link>',
            '<link name="platform">'
            + _inertial(p.platform_mass_kg, (0, 0, 0), ixx, iyy, izz)
            + f"<visual><geometry>{box}</geometry></visual>"
            + f"<collision><geometry>{box}</geometry></collision></link>",
            '<joint name="bench_z" type="prismatic"><parent link="bench_base"/>'
            f'<child link="bench_lift"/><origin xyz="0 0 {p.pivot_height_m}"/>'
            '<axis xyz="0 0 1"/><limit lower="-0.3" upper="0.3" effort="1e4" velocity="5"/></joint>',
            '<joint name="bench_pitch_joint" type="revolute"><parent link="bench_lift"/>'
            '<child link="bench_pitch"/><axis xyz="0 1 0"/>'
            '<limit lower="-1.4" upper="1.4" effort="1e4" velocity="20"/></joint>',
            '<joint name="bench_roll_joint" type="revolute"><parent link="bench_pitch"/>'
            '<child link="platform"/><axis xyz="1 0 0"/>'
            '<limit lower="-1.4" upper="1.4" effort="1e4" velocity="20"/></joint>',
            "</robot>",
        ]
    )


def knee_angles(m_alpha: float, m_beta: float, p: RobotParams | None = None) -> tuple[float, float]:
    """Passive knee angles that close the five-bar for the given motor angles [rad]."""
    from doggo_policy.kinematics import foot_position, knee_positions

    p = p or RobotParams()
    fx, fz = foot_position(m_alpha, m_beta)
    (ax, az), (bx, bz) = knee_positions(m_alpha, m_beta)
    # Link direction angle, measured as a rotation about -y from +x: atan2(z, x).
    abs_alpha_lower = math.atan2(fz - az, fx - ax)
    abs_beta_lower = math.atan2(fz - bz, fx - bx)
    # Both upper-link frames are the trunk frame rotated by the motor angle (the beta rod just
    # extends along -x); lower links extend along their own +x: knee = absolute - parent.
    k_alpha = abs_alpha_lower - m_alpha
    k_beta = abs_beta_lower - m_beta
    wrap = lambda a: (a + math.pi) % (2.0 * math.pi) - math.pi  # noqa: E731
    return wrap(k_alpha), wrap(k_beta)
