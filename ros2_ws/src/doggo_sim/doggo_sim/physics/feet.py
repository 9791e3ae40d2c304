"""Where the robot's feet are and how they move on the platform.

:class:`FootGeometry` reads a :class:`~doggo_sim.physics.scene.Scene`'s foot points (the
lower links' ends), where the robot stands on the platform, how fast its feet slide along it,
how far the foot closures open, and how many feet touch the platform.
"""

from __future__ import annotations

import math

import numpy as np

from doggo_sim.physics.bullet import bullet_client, pb
from doggo_sim.physics.robot_model import RobotParams
from doggo_sim.physics.scene import Scene


class FootGeometry:
    """Foot reads of one scene (no state of their own)."""

    def __init__(
        self, p: bullet_client.BulletClient, scene: Scene, robot_params: RobotParams
    ) -> None:
        self._p = p
        self._cid: int = p._client  #: raw client id for the hot path
        self._scene = scene
        self._lower_link_m = robot_params.lower_link_m
        self._foot_radius_m = robot_params.foot_radius_m

    def foot_point(self, link: int, offset: float) -> np.ndarray:
        """The world point ``offset`` [m] along a link's x axis from its centre of mass."""
        s = self._p.getLinkState(self._scene.robot, link, computeForwardKinematics=1)
        pos, orn = s[4], s[5]
        rot = np.array(self._p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return np.asarray(pos) + rot @ np.array([offset, 0.0, 0.0])

    def constraint_error(self) -> float:
        """Largest distance between the two lower-link foot points of any leg [m]."""
        L2 = self._lower_link_m
        worst = 0.0
        for a, b in self._scene.leg_lower:
            pa = self.foot_point(a, L2)
            pb_ = self.foot_point(b, L2)
            worst = max(worst, float(np.linalg.norm(pa - pb_)))
        return worst

    def stance_on_platform(self) -> tuple[float, float]:
        """Mean of the four foot points in the platform's frame, x and y [m].

        Where the robot stands on the platform, independent of how the trunk sways or the
        platform tilts: its change over an episode is how far the robot walked.
        """
        p, scene = self._p, self._scene
        ps = p.getLinkState(scene.bench, scene.platform_link)
        inv_pos, inv_orn = p.invertTransform(ps[4], ps[5])
        half = self._lower_link_m / 2.0
        xs, ys = 0.0, 0.0
        foot_links = scene.foot_links
        for a in foot_links:
            x, y, _ = p.multiplyTransforms(
                inv_pos, inv_orn, tuple(self.foot_point(a, half)), (0, 0, 0, 1)
            )[0]
            xs += x
            ys += y
        n = len(foot_links)
        return xs / n, ys / n

    def foot_slip_speed(self) -> float:
        """Sum over the four feet of their speed along the platform's surface [m/s].

        The velocity of each foot sphere's centre relative to the platform point beneath it
        (at the sphere's lowest point), with the component along the platform's normal
        removed: zero for feet that stay where they stand, so it measures shuffling and
        sliding (a policy that does either walks off the bench over tens of seconds), not the
        legs' extension that levels the trunk.  A foot rolling on its sphere counts too (its
        centre moves along the surface).
        """
        # Plain floats: numpy's per-call overhead on 3-vectors costs more than the physics here.
        p, cid, scene = pb, self._cid, self._scene
        half = self._lower_link_m / 2.0
        rad = self._foot_radius_m
        ps = p.getLinkState(
            scene.bench, scene.platform_link, computeLinkVelocity=1, physicsClientId=cid
        )
        (ox, oy, oz), (vx, vy, vz), (wx, wy, wz) = ps[4], ps[6], ps[7]
        m = p.getMatrixFromQuaternion(ps[5])
        nx, ny, nz = m[2], m[5], m[8]  # the platform's z axis in the world
        total = 0.0
        for s in p.getLinkStates(
            scene.robot, scene.foot_links, computeLinkVelocity=1, physicsClientId=cid
        ):
            (px, py, pz), r = s[4], p.getMatrixFromQuaternion(s[5])
            ax, ay, az = half * r[0], half * r[3], half * r[6]  # link x axis * L2 / 2
            # The foot sphere's lowest point, where the platform's velocity is taken.
            fx, fy, fz = px + ax - rad * nx, py + ay - rad * ny, pz + az - rad * nz
            (lx, ly, lz), (qx, qy, qz) = s[6], s[7]
            # sphere centre's velocity (link velocity + w x offset) minus the platform's there
            dx, dy, dz = fx - ox, fy - oy, fz - oz
            rx = lx + qy * az - qz * ay - (vx + wy * dz - wz * dy)
            ry = ly + qz * ax - qx * az - (vy + wz * dx - wx * dz)
            rz = lz + qx * ay - qy * ax - (vz + wx * dy - wy * dx)
            along = rx * nx + ry * ny + rz * nz
            total += math.sqrt(
                (rx - along * nx) ** 2 + (ry - along * ny) ** 2 + (rz - along * nz) ** 2
            )
        return total

    def feet_in_contact(self) -> int:
        """How many feet touch the platform."""
        scene = self._scene
        contacts = self._p.getContactPoints(scene.robot, scene.bench)
        links = {c[3] for c in contacts}
        return sum(1 for a, _ in scene.leg_lower if a in links)
