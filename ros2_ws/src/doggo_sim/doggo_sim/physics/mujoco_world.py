"""The MuJoCo world: the same robot, bench, actuators and reads as :class:`DoggoWorld`.

The model is :func:`~doggo_sim.physics.mujoco_model.scene_mjcf` of the config's parameters;
the joints run the same ODrive cascade (:class:`~doggo_sim.physics.actuator_model.LinkActuator`)
on the same firmware estimates (:class:`~doggo_sim.physics.joint_sensing.FirmwareEstimates`)
every physics step at the same rate, and the platform follows the same profile.  The one
module of the package that imports mujoco (``mujoco_model`` only writes text).
"""

from __future__ import annotations

import math
import os
import tempfile
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from bench_driver.profiles import DisturbanceProfile, ProfileConfig
from doggo_policy import contract
from doggo_policy.kinematics import foot_position
from doggo_sim.physics.joint_sensing import FirmwareEstimates
from doggo_sim.physics.mujoco_model import foot_solref, scene_mjcf, trunk_box_inertia
from doggo_sim.physics.robot_model import knee_angles
from doggo_sim.physics.world_base import WorldBase, checked_targets

if TYPE_CHECKING:
    from doggo_sim.physics.sim_config import SimConfig


def compile_model(xml: str) -> mujoco.MjModel:
    """Compile MJCF text; on failure, MuJoCo's own message and the file it was given."""
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        fd, path = tempfile.mkstemp(prefix="doggo_scene_", suffix=".xml")
        with os.fdopen(fd, "w") as f:
            f.write(xml)
        raise ValueError(f"MuJoCo could not compile the scene ({path}): {exc}") from None


def _wxyz_to_xyzw(q: np.ndarray) -> tuple[float, float, float, float]:
    w, x, y, z = q.tolist()
    return (x, y, z, w)


def _strided(addresses: list[int], what: str) -> slice:
    """Evenly spaced addresses as one slice (a view of MjData's arrays, not a copy); the
    generated model lays every group of joints out that way (ValueError if not)."""
    a = [int(x) for x in addresses]
    step = a[1] - a[0] if len(a) > 1 else 1
    if step < 1 or a != list(range(a[0], a[0] + step * len(a), step)):
        raise ValueError(f"the model's {what} addresses {a} are not evenly spaced")
    return slice(a[0], a[-1] + 1, step)


class MujocoWorld(WorldBase):
    """One MuJoCo model and data holding the robot and the bench (``DoggoWorld``'s API)."""

    def __init__(self, cfg: SimConfig, gui: bool = False) -> None:
        if gui:
            raise ValueError("the MuJoCo engine has no GUI here (use engine pybullet)")
        self.cfg = cfg
        self.model = m = compile_model(scene_mjcf(cfg.robot, cfg.bench, cfg.physics_dt))
        self.data = mujoco.MjData(m)
        self._ids(m)
        self._views()
        self.profile = DisturbanceProfile(ProfileConfig(mode="off"))
        self.frozen = False
        self.t = 0.0
        self.torques = np.zeros(contract.NUM_JOINTS)
        self.targets = contract.nominal_array()
        self._act = cfg.actuator
        self._sense = FirmwareEstimates(cfg.encoder, cfg.physics_dt, cfg.encoder_model)
        self._strength = cfg.motor_strength
        self._foot_scale = 1.0
        self._measured: tuple[np.ndarray, np.ndarray] | None = None
        self._bench_next = np.zeros(3)
        self._strokes = (0.0, 0.0, 0.0)
        self._set_foot_contact()
        self.reset()

    def _ids(self, m: mujoco.MjModel) -> None:
        """Addresses of the joints, bodies, pairs and equalities the world steps and reads."""
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
        bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        motors = [jid(n) for n in contract.JOINT_NAMES]
        knees = [jid(f"{n}_knee") for n in contract.JOINT_NAMES]
        bench = [jid(n) for n in ("bench_z", "bench_pitch_joint", "bench_roll_joint")]
        self._mq = _strided([m.jnt_qposadr[j] for j in motors], "motor qpos")
        self._mv = _strided([m.jnt_dofadr[j] for j in motors], "motor dof")
        self._kq = np.array([m.jnt_qposadr[j] for j in knees])
        self._bq = _strided([m.jnt_qposadr[j] for j in bench], "bench qpos")
        self._bv = _strided([m.jnt_dofadr[j] for j in bench], "bench dof")
        self._trunk = bid("base_link")
        self._fq = m.jnt_qposadr[jid("trunk")]
        self._fv = m.jnt_dofadr[jid("trunk")]
        self._platform = bid("platform")
        self._foot_bodies = [bid(f"{leg}_alpha_lower") for leg in contract.LEG_NAMES]
        sid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n)  # noqa: E731
        self._foot_sites = [
            (sid(f"{leg}_alpha_foot"), sid(f"{leg}_beta_foot")) for leg in contract.LEG_NAMES
        ]
        gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        self._foot_geoms = {gid(f"{leg}_foot") for leg in contract.LEG_NAMES}
        self._platform_geom = gid("platform")
        pid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PAIR, n)  # noqa: E731
        self._foot_pairs = [pid(f"{leg}_foot") for leg in contract.LEG_NAMES]

    def _views(self) -> None:
        """Views of MjData's arrays the hot path reads and writes (its buffers live as long
        as ``self.data``, which the world never replaces)."""
        d = self.data
        self._qpos, self._qpos_m, self._qvel_m = d.qpos, d.qpos[self._mq], d.qvel[self._mv]
        self._qpos_b, self._qvel_b = d.qpos[self._bq], d.qvel[self._bv]
        self._frc_m = d.qfrc_applied[self._mv]

    # ----------------------------------------------------------------------------------------
    def _set_foot_contact(self) -> None:
        """The rubber feet's stiffness and damping as solref / solimp (:func:`foot_solref`),
        with MuJoCo's inverse mass of each foot-platform contact."""
        m, r = self.model, self.cfg.robot
        k, c = r.foot_contact_stiffness_n_per_m, r.foot_contact_damping_n_s_per_m
        for pair, body in zip(self._foot_pairs, self._foot_bodies, strict=True):
            if k is None:  # rigid: MuJoCo's default contact
                continue
            inv_w = float(m.body_invweight0[body, 0] + m.body_invweight0[self._platform, 0])
            mp = foot_solref(
                k * self._foot_scale,
                (c or 0.0) * math.sqrt(self._foot_scale),
                inv_w,
                self.cfg.physics_dt,
            )
            m.pair_solref[pair] = mp.solref
            m.pair_solimp[pair] = mp.solimp

    def foot_contact_mapping(self, leg: int = 0) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The (solref, solimp) the world gave one foot's contact pair."""
        pair = self._foot_pairs[leg]
        m = self.model
        return tuple(map(float, m.pair_solref[pair])), tuple(map(float, m.pair_solimp[pair]))

    def close(self) -> None:
        """Nothing to release (MuJoCo's model and data are freed with the object)."""

    def set_motor_strength(self, strength: float) -> None:
        """Real / configured torque constant (scales produced, not reported, torque)."""
        if not (math.isfinite(strength) and strength > 0):
            raise ValueError(f"motor strength must be > 0, got {strength}")
        self._strength = float(strength)

    def set_trunk_mass(self, mass_kg: float) -> None:
        """Change the trunk mass (inertia scaled with it); the contacts' inverse mass anew."""
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            raise ValueError(f"trunk mass must be > 0, got {mass_kg}")
        m = self.model
        m.body_mass[self._trunk] = mass_kg
        m.body_inertia[self._trunk] = trunk_box_inertia(mass_kg, self.cfg.robot.trunk_size_m)
        mujoco.mj_setConst(m, self.data)
        self._set_foot_contact()

    def set_foot_stiffness_scale(self, scale: float) -> None:
        """Scale the feet's contact stiffness (damping at the same loss factor)."""
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"foot stiffness scale must be > 0, got {scale}")
        self._foot_scale = float(scale)
        self._set_foot_contact()

    def set_joint_friction(self, torque_nm: float) -> None:
        """Coulomb friction of the eight motor joints [N·m at the link] (``dof_frictionloss``)."""
        self.model.dof_frictionloss[self._mv] = float(torque_nm)

    def set_friction(self, foot_friction: float) -> None:
        """The feet's friction coefficient (combined with the platform's by product)."""
        mu = foot_friction * self.cfg.bench.friction
        for pair in self._foot_pairs:
            self.model.pair_friction[pair, :2] = mu

    # ----------------------------------------------------------------------------------------
    def _refresh(self) -> None:
        """Positions and velocities of every body from the current state (for the reads)."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)

    def reset(
        self,
        profile: DisturbanceProfile | None = None,
        joint_positions: tuple[float, ...] | list[float] | None = None,
        frozen: bool = False,
    ) -> None:
        """Drop the robot onto the platform (at the profile's t = 0 pose), time zero."""
        m, d = self.model, self.data
        self.frozen = frozen
        if profile is not None:
            self.profile = profile
        q = list(joint_positions if joint_positions is not None else contract.NOMINAL_POSITIONS)
        self.t = 0.0
        mujoco.mj_resetData(m, d)
        bench0 = self._bench_targets(0.0)
        self._qpos_b[:] = bench0
        self._bench_next = bench0
        depth = 0.0
        for i in range(len(contract.LEG_NAMES)):
            ma, mb = q[2 * i], q[2 * i + 1]
            self._qpos_m[2 * i : 2 * i + 2] = (ma, mb)
            d.qpos[self._kq[2 * i : 2 * i + 2]] = knee_angles(ma, mb, self.cfg.robot)
            depth = max(depth, -foot_position(ma, mb)[1])
        self._refresh()
        centre = d.xpos[self._platform].copy()
        rot = d.xmat[self._platform].reshape(3, 3)
        lift = self.cfg.bench.platform_size_m[2] / 2.0 + depth + self.cfg.robot.foot_radius_m
        d.qpos[self._fq : self._fq + 3] = centre + (lift + 0.002) * rot[:, 2]
        d.qpos[self._fq + 3 : self._fq + 7] = d.xquat[self._platform]
        self.targets = np.array(q, dtype=float)
        self._sense.reset()
        self._refresh()
        self._measure()

    def step(self, targets: np.ndarray | list[float] | tuple[float, ...]) -> None:
        """Advance one control period holding the given joint targets [rad] (clamped)."""
        self.targets = tgt = checked_targets(targets)
        m, d = self.model, self.data
        n, dt, cdt = self.cfg.physics_substeps, self.cfg.physics_dt, self.cfg.control_dt
        prev = self._bench_next
        self._bench_next = nxt = self._bench_targets(self.t + cdt)
        # The stiff drives: the platform on the profile's straight line through the period
        # (plain floats: three values, cheaper than numpy's per-call cost; the same operations).
        p0, delta = prev.tolist(), (nxt - prev).tolist()
        bench_vel = [x / cdt for x in delta]
        bench_q = [[a + (k / n) * b for a, b in zip(p0, delta, strict=True)] for k in range(n)]
        tgt_l, strength, act, drive = tgt.tolist(), self._strength, self._act, self._sense.drive
        qpos_m, qvel_m, frc_m = self._qpos_m, self._qvel_m, self._frc_m
        for k in range(n):  # views of MjData's arrays (_views): no index arrays, no copies
            self._qpos_b[:] = bench_q[k]
            self._qvel_b[:] = bench_vel
            frc_m[:] = drive(act, tgt_l, qpos_m.tolist(), qvel_m.tolist(), strength)
            mujoco.mj_step(m, d)
            self.t += dt
        if not np.isfinite(self._qpos).all():
            raise FloatingPointError("MuJoCo's state diverged (non-finite positions)")
        self._refresh()
        self._measure()

    def _measure(self) -> None:
        """What the bridge reads now (estimates, the controller's torque output)."""
        q, dq = self._sense.estimates(self._qpos_m.tolist(), self._qvel_m.tolist(), advance=False)
        self.torques = np.array(self._act.torques(self.targets.tolist(), q, dq))
        self._measured = (np.array(q), np.array(dq))

    # ----------------------------------------------------------------------------------------
    def joint_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions [rad], velocities [rad/s], torques [N·m] as the ODrive bridge reads them."""
        q, dq = self._measured if self._measured is not None else self.true_joint_state()
        return q.copy(), dq.copy(), self.torques.copy()

    def true_joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The engine's joint positions [rad] and velocities [rad/s]."""
        return self._qpos_m.copy(), self._qvel_m.copy()

    def trunk_pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Trunk position [m] and orientation (x, y, z, w) in the world."""
        x, y, z, qw, qx, qy, qz = self._qpos[self._fq : self._fq + 7].tolist()
        return (x, y, z), (qx, qy, qz, qw)

    def trunk_velocity(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Trunk linear [m/s] and angular [rad/s] velocity in the world."""
        d = self.data
        v = d.qvel[self._fv : self._fv + 6]
        w = d.xmat[self._trunk].reshape(3, 3) @ v[3:6]  # MuJoCo: angular in the body frame
        return tuple(float(x) for x in v[:3]), tuple(float(x) for x in w)

    def _body_velocity(self, body: int, point: np.ndarray | None = None) -> np.ndarray:
        """(angular, linear) world velocity of a body at its origin or at ``point``."""
        res = np.zeros(6)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, body, res, 0)
        if point is not None:
            res[3:] += np.cross(res[:3], point - self.data.xpos[body])
        return res

    def platform_state(self) -> tuple[tuple[float, ...], ...]:
        """Platform position, orientation (x,y,z,w), linear and angular velocity (world)."""
        d = self.data
        vel = self._body_velocity(self._platform)
        pos = tuple(float(x) for x in d.xpos[self._platform])
        return pos, self.platform_orientation(), tuple(vel[3:].tolist()), tuple(vel[:3].tolist())

    def bench_joint_positions(self) -> tuple[float, float, float]:
        """The platform's z [m], pitch and roll [rad] as its joints stand now."""
        z, pitch, roll = self._qpos_b.tolist()
        return z, pitch, roll

    def platform_orientation(self) -> tuple[float, float, float, float]:
        """Platform orientation (x, y, z, w) in the world."""
        return _wxyz_to_xyzw(self.data.xquat[self._platform])

    def _feet(self) -> list[np.ndarray]:
        """The four foot points (the alpha lower links' ends) in the world [m]."""
        return [self.data.site_xpos[a].copy() for a, _ in self._foot_sites]

    def constraint_error(self) -> float:
        """Largest distance between the two lower-link foot points of any leg [m]."""
        sx = self.data.site_xpos
        return max(float(np.linalg.norm(sx[a] - sx[b])) for a, b in self._foot_sites)

    def stance_on_platform(self) -> tuple[float, float]:
        """Mean of the four foot points in the platform's frame, x and y [m]."""
        d = self.data
        rot, o = d.xmat[self._platform].reshape(3, 3), d.xpos[self._platform]
        local = [rot.T @ (f - o) for f in self._feet()]
        return float(np.mean([p[0] for p in local])), float(np.mean([p[1] for p in local]))

    def foot_slip_speed(self) -> float:
        """Sum over the feet of the sphere centres' speed along the platform [m/s]."""
        d, rad = self.data, self.cfg.robot.foot_radius_m
        n = d.xmat[self._platform].reshape(3, 3)[:, 2]
        total = 0.0
        for body, f in zip(self._foot_bodies, self._feet(), strict=True):
            rel = (
                self._body_velocity(body, f)[3:]
                - self._body_velocity(self._platform, f - rad * n)[3:]
            )
            total += float(np.linalg.norm(rel - (rel @ n) * n))
        return total

    def feet_in_contact(self) -> int:
        """How many feet touch the platform (contacts of the last physics step)."""
        d = self.data
        feet = {
            int(g)
            for c in d.contact[: d.ncon]
            for g in (c.geom1, c.geom2)
            if int(g) in self._foot_geoms and c.dist <= 0.0
        }
        return len(feet)
