"""Tilt and balance-efficiency metrics of the paper (Eq. 5-12).

Pure Python + math so that the rig's monitor node and the simulator share one definition.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def tilt_from_quaternion(q: Sequence[float]) -> float:
    """theta_z [rad]: angle between the body z axis and the world z axis (Eq. 5-8).

    ``q`` is x, y, z, w (ROS order) and need not be normalised.  The body z axis in the world
    is the third column of R; its dot product with world z is ``1 - 2 (x^2 + y^2)`` for a unit
    quaternion.  Raises ValueError for a non-finite or zero quaternion.
    """
    x, y, z, w = map(float, q)
    n2 = x * x + y * y + z * z + w * w
    if not math.isfinite(n2) or n2 < 1e-12:
        raise ValueError(f"invalid quaternion {tuple(q)}")
    cos_tilt = 1.0 - 2.0 * (x * x + y * y) / n2
    return math.acos(min(1.0, max(-1.0, cos_tilt)))


def tilt_from_euler(roll: float, pitch: float, yaw: float = 0.0) -> float:
    """theta_z [rad] from Euler angles via the paper's rotation matrix (Eq. 5, 7, 8)."""
    a, b = roll, pitch
    # Third row of R in Eq. 5 applied to z0 gives z1 = R z0 = R[:, 2]; its z entry:
    z1 = (-math.sin(b), math.sin(a) * math.cos(b), math.cos(a) * math.cos(b))
    norm = math.sqrt(sum(c * c for c in z1))
    return math.acos(min(1.0, max(-1.0, z1[2] / norm)))


def eta_percent(reference_tilt: float, robot_tilt: float) -> float | None:
    """Balance efficiency [%] of a robot against a reference (Eq. 9-12).

    ``100 (reference - robot) / reference`` of two tilts, or of their means over a run (Eq. 11 /
    12: the means, not the mean of per-sample ratios).  The one rule for "undefined": None
    where the reference is zero or either value is not finite.
    """
    if not (math.isfinite(reference_tilt) and math.isfinite(robot_tilt)) or reference_tilt == 0.0:
        return None
    return 100.0 * (reference_tilt - robot_tilt) / reference_tilt


class RunningEta:
    """Running means of a reference tilt and a robot tilt, giving Eq. 11 at any time."""

    def __init__(self) -> None:
        self.count = 0
        self.sum_reference = 0.0
        self.sum_robot = 0.0

    def add(self, reference_tilt: float, robot_tilt: float) -> None:
        """Add one pair of simultaneous tilt samples [rad]; a non-finite pair is skipped."""
        if not (math.isfinite(reference_tilt) and math.isfinite(robot_tilt)):
            return
        self.count += 1
        self.sum_reference += reference_tilt
        self.sum_robot += robot_tilt

    @property
    def mean_reference(self) -> float:
        return self.sum_reference / self.count if self.count else float("nan")

    @property
    def mean_robot(self) -> float:
        return self.sum_robot / self.count if self.count else float("nan")

    @property
    def eta_percent(self) -> float | None:
        """Eq. 11 of the samples so far [%] (:func:`eta_percent` of the means; None before any)."""
        if not self.count:
            return None
        return eta_percent(self.mean_reference, self.mean_robot)

    @property
    def eta(self) -> float | None:
        """:attr:`eta_percent` as a fraction (the unit of the ``/balance/eta_pf`` topic)."""
        pct = self.eta_percent
        return None if pct is None else pct / 100.0
