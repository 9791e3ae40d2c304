"""The ``recorded`` disturbance: the bench's measured motion as a profile the sim's world plays.

From ``/bench/joint_states`` (the three actuator heights [m]) or, where a bag has none, from
``/bench/imu``'s orientation (roll and pitch through ``strokes_for_pose`` at mid height).
Strokes are linearly interpolated between samples and held before the first and after the
last.  Its ``cfg`` is an ``off`` profile's (so the world applies no fade-in or noise) with the
sim bench's stroke limit.
"""

from __future__ import annotations

import numpy as np

from bench_driver.profiles import BenchGeometry, DisturbanceProfile, ProfileConfig, strokes_for_pose
from doggo_policy.orientation import to_rpy
from doggo_sim.physics.robot_model import BenchParams

BENCH_SOURCES = ("auto", "heights", "imu")


class RecordedProfile(DisturbanceProfile):
    """Strokes [m] at times ``t`` [s from the profile's start] (see module docstring)."""

    mode = "recorded"

    def __init__(self, t: np.ndarray, strokes: np.ndarray) -> None:
        super().__init__(ProfileConfig(mode="off", stroke_limit_m=BenchParams().stroke_limit_m))
        t, strokes = np.asarray(t, dtype=float), np.asarray(strokes, dtype=float)
        if t.ndim != 1 or strokes.shape != (len(t), 3) or len(t) < 2:
            raise ValueError(f"expected n >= 2 times and (n, 3) strokes, got {strokes.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(strokes))):
            raise ValueError("recorded bench motion has non-finite values")
        self.t, self.recorded = t, strokes

    def clean_strokes(self, t: float) -> tuple[float, float, float]:
        s = [float(np.interp(t, self.t, self.recorded[:, k])) for k in range(3)]
        return s[0], s[1], s[2]


def strokes_from_orientation(
    quats: np.ndarray, geometry: BenchGeometry | None = None
) -> np.ndarray:
    """Actuator strokes [m] that put the platform at each orientation (x, y, z, w), z = 0."""
    geometry = geometry or BenchGeometry()
    out = []
    for q in quats:
        roll, pitch, _ = to_rpy(q)
        out.append(strokes_for_pose(0.0, roll, pitch, geometry))
    return np.asarray(out, dtype=float)
