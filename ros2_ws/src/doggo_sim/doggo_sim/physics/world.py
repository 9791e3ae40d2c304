"""The PyBullet world: Doggo standing on the 3-DoF bench, stepped one control period at a time.

Shared by the Gymnasium env, the evaluation runner and the ROS sim node, so all of them run
the same physics.  Each joint's actuator is the rig's ODrive position cascade seen at the link
(:mod:`doggo_sim.physics.actuator_model`, derived from :data:`doggo_policy.actuator.ODRIVE`, the
settings ``odrive_setup`` writes), evaluated every physics step.  What :meth:`joint_states`
returns is what the ODrive bridge reads: the encoder count, the PLL's delayed velocity and
the controller's torque output at the read instant (gear ratio x 8.27 Iq / KV).  The platform is a dynamic
body driven by stiff joint motors along the profile, so the robot feels its accelerations
through the foot contacts.  Loading the bodies is :mod:`doggo_sim.physics.scene`'s job, the
foot reads (stance, slip, contacts) :mod:`doggo_sim.physics.feet`'s.
"""

from __future__ import annotations

import math

import numpy as np

from bench_driver.profiles import DisturbanceProfile, ProfileConfig
from doggo_policy import contract
from doggo_policy.kinematics import foot_position
from doggo_sim.physics.bullet import bullet_client, client, pb
from doggo_sim.physics.feet import FootGeometry
from doggo_sim.physics.joint_sensing import FirmwareEstimates
from doggo_sim.physics.robot_model import knee_angles
from doggo_sim.physics.scene import foot_contact, load_scene
from doggo_sim.physics.sim_config import SimConfig as SimConfig  # re-exported: the old home
from doggo_sim.physics.world_base import WorldBase, checked_targets

_BENCH_FORCES = [5000.0, 2000.0, 2000.0]  #: z [N], pitch and roll [N·m] drive limits
_BENCH_GAINS = [0.9, 0.9, 0.9]
_BENCH_VEL_GAINS = [1.0, 1.0, 1.0]


def _positions_velocities(states: list) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities out of getJointStates' tuples."""
    arr = np.array([s[:2] for s in states], dtype=float)
    return arr[:, 0], arr[:, 1]


class DoggoWorld(WorldBase):
    """One PyBullet client holding the robot and the bench."""

    def __init__(self, cfg: SimConfig | None = None, gui: bool = False) -> None:
        self.cfg = cfg or SimConfig()
        self._p = client(gui)
        self._cid: int = self._p._client  #: raw client id for the hot path
        self._configure_engine()
        self.scene = scene = load_scene(self._p, self.cfg.robot, self.cfg.bench)
        self.bench, self.robot = scene.bench, scene.robot
        self.motor_ids, self.knee_ids, self.all_ids = scene.motor_ids, scene.knee_ids, scene.all_ids
        self.leg_lower = scene.leg_lower  #: (alpha lower, beta lower) link of each leg
        self._foot_links = scene.foot_links  #: the links whose ends are the feet
        self.constraints = scene.constraints
        self.bench_ids, self.platform_link = scene.bench_ids, scene.platform_link
        self.feet = FootGeometry(self._p, scene, self.cfg.robot)
        self.profile = DisturbanceProfile(ProfileConfig(mode="off"))
        self.frozen = False  #: hold the platform at the profile's t = 0 pose (settling)
        self.t = 0.0
        self.torques = np.zeros(contract.NUM_JOINTS)
        self.targets = contract.nominal_array()
        self._act = self.cfg.actuator
        #: The firmware's estimates and the PLL delay's history (shared with MuJoCo's world).
        self._sense = FirmwareEstimates(
            self.cfg.encoder, self.cfg.physics_dt, self.cfg.encoder_model
        )
        self._strength = self.cfg.motor_strength
        self._measured: tuple[np.ndarray, np.ndarray] | None = None
        self._bench_prev = np.zeros(3)
        self._bench_next = np.zeros(3)
        self._strokes = (0.0, 0.0, 0.0)
        self.set_motor_strength(self.cfg.motor_strength)
        self.reset()

    def _configure_engine(self) -> None:
        """Gravity, the physics step, the solver and its error reduction."""
        p = self._p
        p.setGravity(0, 0, -9.81)
        p.setPhysicsEngineParameter(
            fixedTimeStep=self.cfg.physics_dt,
            numSolverIterations=self.cfg.solver_iterations,
            numSubSteps=0,
            enableConeFriction=1,
            erp=self.cfg.constraint_erp,
            contactERP=0.2,
            frictionERP=0.2,
        )

    # ----------------------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the PyBullet client."""
        try:
            self._p.disconnect()
        except pb.error:
            pass

    def set_motor_strength(self, strength: float) -> None:
        """Real / configured torque constant: scales the torque the motors produce (domain
        randomisation), not the torque the firmware reports."""
        if not (math.isfinite(strength) and strength > 0):
            raise ValueError(f"motor strength must be > 0, got {strength}")
        self._strength = float(strength)

    def set_trunk_mass(self, mass_kg: float) -> None:
        """Change the trunk mass (inertia scaled with it)."""
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise ValueError(f"trunk mass must be > 0, got {mass_kg}")
        sx, sy, sz = self.cfg.robot.trunk_size_m
        inertia = (
            mass_kg * (sy * sy + sz * sz) / 12.0,
            mass_kg * (sx * sx + sz * sz) / 12.0,
            mass_kg * (sx * sx + sy * sy) / 12.0,
        )
        self._p.changeDynamics(self.robot, -1, mass=mass_kg, localInertiaDiagonal=inertia)

    def set_foot_stiffness_scale(self, scale: float) -> None:
        """Scale the rubber feet's contact stiffness (damping kept at the same loss factor)."""
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"foot stiffness scale must be > 0, got {scale}")
        contact = foot_contact(self.cfg.robot)
        if not contact:
            return
        k, c = contact["contactStiffness"] * scale, contact["contactDamping"] * math.sqrt(scale)
        for a in self._foot_links:
            self._p.changeDynamics(self.robot, a, contactStiffness=k, contactDamping=c)

    def set_joint_friction(self, torque_nm: float) -> None:
        """Coulomb friction of the eight motor joints [N·m at the link]: PyBullet's velocity
        motor held at 0 with this largest force, beside the cascade's joint torques."""
        pb.setJointMotorControlArray(
            self.robot,
            self.motor_ids,
            pb.VELOCITY_CONTROL,
            targetVelocities=[0.0] * len(self.motor_ids),
            forces=[float(torque_nm)] * len(self.motor_ids),
            physicsClientId=self._cid,
        )

    def set_friction(self, foot_friction: float) -> None:
        """Set the feet's lateral friction coefficient."""
        for a, _ in self.leg_lower:
            self._p.changeDynamics(self.robot, a, lateralFriction=foot_friction)

    # ----------------------------------------------------------------------------------------
    def reset(
        self,
        profile: DisturbanceProfile | None = None,
        joint_positions: tuple[float, ...] | list[float] | None = None,
        frozen: bool = False,
    ) -> None:
        """Drop the robot onto the platform (at the profile's t = 0 pose), time zero.

        With ``frozen`` the platform stays at that pose until :meth:`start_disturbance`.
        """
        p = self._p
        self.frozen = frozen
        if profile is not None:
            self.profile = profile
        q = list(joint_positions if joint_positions is not None else contract.NOMINAL_POSITIONS)
        self.t = 0.0
        bench0 = self._bench_targets(0.0)
        for j, v in zip(self.bench_ids, bench0, strict=True):
            p.resetJointState(self.bench, j, float(v), 0.0)
        self._bench_prev = bench0
        self._bench_next = bench0
        depth = 0.0
        for i in range(len(contract.LEG_NAMES)):
            ma, mb = q[2 * i], q[2 * i + 1]
            ka, kb = knee_angles(ma, mb, self.cfg.robot)
            p.resetJointState(self.robot, self.motor_ids[2 * i], ma, 0.0)
            p.resetJointState(self.robot, self.motor_ids[2 * i + 1], mb, 0.0)
            p.resetJointState(self.robot, self.knee_ids[2 * i], ka, 0.0)
            p.resetJointState(self.robot, self.knee_ids[2 * i + 1], kb, 0.0)
            depth = max(depth, -foot_position(ma, mb)[1])
        # Stand the robot square on the platform as it is at t = 0 (tilted for most sine
        # settings): all four feet 2 mm above its surface, the trunk parallel to it.
        centre, orn = p.getLinkState(self.bench, self.platform_link, computeForwardKinematics=1)[
            4:6
        ]
        normal = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
        lift = self.cfg.bench.platform_size_m[2] / 2.0 + depth + self.cfg.robot.foot_radius_m
        base = np.asarray(centre) + (lift + 0.002) * normal
        p.resetBasePositionAndOrientation(self.robot, tuple(base.tolist()), orn)
        p.resetBaseVelocity(self.robot, (0, 0, 0), (0, 0, 0))
        self.targets = np.array(q, dtype=float)
        self._sense.reset()
        self._measure()

    def step(self, targets: np.ndarray | list[float] | tuple[float, ...]) -> None:
        """Advance one control period holding the given joint targets [rad] (clamped)."""
        self.targets = tgt = checked_targets(targets)
        # The hot loop runs on Python floats (8 joints: cheaper than numpy's per-call cost) and
        # calls the pybullet module directly with the client id (the BulletClient wrapper
        # builds a functools.partial on every attribute access).
        cid = self._cid
        n = self.cfg.physics_substeps
        dt = self.cfg.physics_dt
        self._bench_prev = prev = self._bench_next
        self._bench_next = nxt = self._bench_targets(self.t + self.cfg.control_dt)
        bench_vel = ((nxt - prev) / self.cfg.control_dt).tolist()
        prev_l, delta_l = prev.tolist(), (nxt - prev).tolist()
        robot, motors, bench, bench_ids = self.robot, self.motor_ids, self.bench, self.bench_ids
        tgt_l = tgt.tolist()
        strength, act, drive = self._strength, self._act, self._sense.drive
        for k in range(n):
            frac = (k + 1) / n
            pb.setJointMotorControlArray(
                bench,
                bench_ids,
                pb.POSITION_CONTROL,
                targetPositions=[p0 + frac * d for p0, d in zip(prev_l, delta_l, strict=True)],
                targetVelocities=bench_vel,
                forces=_BENCH_FORCES,
                positionGains=_BENCH_GAINS,
                velocityGains=_BENCH_VEL_GAINS,
                physicsClientId=cid,
            )
            states = pb.getJointStates(robot, motors, physicsClientId=cid)
            q, dq = [s[0] for s in states], [s[1] for s in states]
            pb.setJointMotorControlArray(
                robot,
                motors,
                pb.TORQUE_CONTROL,
                forces=drive(act, tgt_l, q, dq, strength),
                physicsClientId=cid,
            )
            pb.stepSimulation(physicsClientId=cid)
            self.t += dt
        self._measure()

    def _measure(self) -> None:
        """What the bridge reads now: estimates, and the controller's torque output at this
        instant (Iq × the configured torque constant)."""
        states = pb.getJointStates(self.robot, self.motor_ids, physicsClientId=self._cid)
        q, dq = self._sense.estimates([s[0] for s in states], [s[1] for s in states], advance=False)
        self.torques = np.array(self._act.torques(self.targets.tolist(), q, dq))
        self._measured = (np.array(q), np.array(dq))

    # ----------------------------------------------------------------------------------------
    def joint_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions [rad], velocities [rad/s] and torques [N·m] in contract order, as the
        ODrive bridge reads them (encoder count, PLL velocity, controller torque output)."""
        q, dq = self._measured if self._measured is not None else self.true_joint_state()
        return q.copy(), dq.copy(), self.torques.copy()

    def true_joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The physics engine's joint positions [rad] and velocities [rad/s]."""
        return _positions_velocities(
            pb.getJointStates(self.robot, self.motor_ids, physicsClientId=self._cid)
        )

    def trunk_pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Trunk position [m] and orientation (x, y, z, w) in the world."""
        pos, quat = pb.getBasePositionAndOrientation(self.robot, physicsClientId=self._cid)
        return pos, quat

    def trunk_velocity(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Trunk linear [m/s] and angular [rad/s] velocity in the world."""
        return self._p.getBaseVelocity(self.robot)

    def platform_state(
        self,
    ) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """Platform position, orientation (x,y,z,w), linear and angular velocity (world)."""
        s = self._p.getLinkState(self.bench, self.platform_link, computeLinkVelocity=1)
        return s[4], s[5], s[6], s[7]

    def bench_joint_positions(self) -> tuple[float, float, float]:
        """The platform's z [m], pitch and roll [rad] as its joints stand now."""
        z, pitch, roll = (s[0] for s in self._p.getJointStates(self.bench, self.bench_ids))
        return z, pitch, roll

    def platform_orientation(self) -> tuple[float, float, float, float]:
        """Platform orientation (x, y, z, w) in the world."""
        return pb.getLinkState(self.bench, self.platform_link, physicsClientId=self._cid)[5]

    def constraint_error(self) -> float:
        """Largest distance between the two lower-link foot points of any leg [m]."""
        return self.feet.constraint_error()

    def stance_on_platform(self) -> tuple[float, float]:
        """Mean of the four foot points in the platform's frame, x and y [m]
        (:meth:`FootGeometry.stance_on_platform`)."""
        return self.feet.stance_on_platform()

    def foot_slip_speed(self) -> float:
        """Sum over the four feet of their speed along the platform's surface [m/s]
        (:meth:`FootGeometry.foot_slip_speed`)."""
        return self.feet.foot_slip_speed()

    def feet_in_contact(self) -> int:
        """How many feet touch the platform."""
        return self.feet.feet_in_contact()

    @property
    def bullet(self) -> bullet_client.BulletClient:
        """The underlying PyBullet client (for rendering or debugging)."""
        return self._p
