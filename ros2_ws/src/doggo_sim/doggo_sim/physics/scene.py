"""The robot and the bench loaded into a PyBullet client: their bodies, joints and links.

:func:`load_scene` writes both URDFs (:mod:`doggo_sim.physics.robot_model`), loads them,
closes each leg's five-bar linkage at the foot, gives the feet their rubber contact and
returns the ids :class:`~doggo_sim.physics.world.DoggoWorld` steps and reads.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from functools import cache

from doggo_policy import contract
from doggo_sim.physics.bullet import bullet_client, pb
from doggo_sim.physics.robot_model import BenchParams, RobotParams, bench_urdf, robot_urdf


@dataclass(frozen=True)
class Scene:
    """Body, joint and link ids of the robot and the bench in one client."""

    robot: int
    bench: int
    motor_ids: list[int]  #: the eight motor joints, contract order
    knee_ids: list[int]  #: the free knee joints, in the same order
    #: Lower links of each leg: (alpha lower, beta lower); the link index equals the joint index.
    leg_lower: list[tuple[int, int]]
    foot_links: list[int]  #: the links whose ends are the feet (alpha lower links)
    constraints: list[int]  #: the foot closures, one a leg
    bench_ids: list[int]  #: the platform's z, pitch and roll joints
    platform_link: int

    @property
    def all_ids(self) -> list[int]:
        """Motor and knee joints."""
        return self.motor_ids + self.knee_ids


@cache
def _urdf_file(kind: str, params: RobotParams | BenchParams) -> str:
    text = robot_urdf(params) if kind == "robot" else bench_urdf(params)  # type: ignore[arg-type]  # kind picks the params type
    fd, path = tempfile.mkstemp(prefix=f"doggo_{kind}_", suffix=".urdf")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return path


def foot_contact(robot: RobotParams) -> dict[str, float]:
    """The rubber foot's contact stiffness and damping (none: PyBullet's rigid contact)."""
    k = robot.foot_contact_stiffness_n_per_m
    c = robot.foot_contact_damping_n_s_per_m
    return {} if k is None else {"contactStiffness": k, "contactDamping": c or 0.0}


def _joint_ids(p: bullet_client.BulletClient, body: int) -> dict[str, int]:
    """Joint name -> index of one body."""
    return {p.getJointInfo(body, j)[1].decode(): j for j in range(p.getNumJoints(body))}


def _close_legs(
    p: bullet_client.BulletClient,
    robot: int,
    leg_lower: list[tuple[int, int]],
    params: RobotParams,
) -> list[int]:
    """Join each leg's two lower links at the foot; the feet get friction and contact."""
    L2 = params.lower_link_m
    constraints = []
    # Constraint pivots are given in each link's centre-of-mass frame (mid-rod): the foot
    # end of a lower link is L2 / 2 beyond it.
    pivot = (L2 / 2.0, 0.0, 0.0)
    for a, b in leg_lower:
        c = p.createConstraint(robot, a, robot, b, pb.JOINT_POINT2POINT, (0, 0, 0), pivot, pivot)
        p.changeConstraint(c, maxForce=500.0)
        constraints.append(c)
        p.changeDynamics(
            robot,
            a,
            lateralFriction=params.foot_friction,
            rollingFriction=1e-4,
            spinningFriction=1e-3,
            **foot_contact(params),
        )
    return constraints


def load_scene(
    p: bullet_client.BulletClient, robot_params: RobotParams, bench_params: BenchParams
) -> Scene:
    """Load the bench (fixed base) and the robot above it, legs closed, motors off."""
    bench = p.loadURDF(_urdf_file("bench", bench_params), useFixedBase=True)
    robot = p.loadURDF(
        _urdf_file("robot", robot_params),
        basePosition=(0, 0, 1.0),
        flags=pb.URDF_USE_INERTIA_FROM_FILE,
    )
    names = _joint_ids(p, robot)
    motor_ids = [names[n] for n in contract.JOINT_NAMES]
    knee_ids = [names[f"{n}_knee"] for n in contract.JOINT_NAMES]
    all_ids = motor_ids + knee_ids
    # Disable PyBullet's default velocity motors: motors get explicit torques, knees are free.
    p.setJointMotorControlArray(robot, all_ids, pb.VELOCITY_CONTROL, forces=[0.0] * len(all_ids))
    leg_lower = [
        (names[f"{leg}_alpha_knee"], names[f"{leg}_beta_knee"]) for leg in contract.LEG_NAMES
    ]
    constraints = _close_legs(p, robot, leg_lower, robot_params)
    bnames = _joint_ids(p, bench)
    platform_link = bnames["bench_roll_joint"]
    p.changeDynamics(bench, platform_link, lateralFriction=bench_params.friction)
    return Scene(
        robot=robot,
        bench=bench,
        motor_ids=motor_ids,
        knee_ids=knee_ids,
        leg_lower=leg_lower,
        foot_links=[a for a, _ in leg_lower],
        constraints=constraints,
        bench_ids=[bnames["bench_z"], bnames["bench_pitch_joint"], bnames["bench_roll_joint"]],
        platform_link=platform_link,
    )
