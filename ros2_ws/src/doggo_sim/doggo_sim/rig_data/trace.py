"""A run as arrays, one row per control period: what a bag holds and what a replay produces."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Trace:
    """One run sampled once per control period (SI units; quaternions x, y, z, w)."""

    t: np.ndarray  #: (n,) time [s]
    trunk_quat: np.ndarray  #: (n, 4) /imu/data orientation (what the IMU reports)
    bench_quat: np.ndarray  #: (n, 4) /bench/imu orientation
    strokes: np.ndarray  #: (n, 3) /bench/joint_states actuator heights [m]
    q: np.ndarray  #: (n, 8) measured joint positions [rad]
    dq: np.ndarray  #: (n, 8) measured joint velocities [rad/s]
    tau: np.ndarray  #: (n, 8) reported link torques [N·m]
    command: np.ndarray  #: (n, 8) joint targets sent after this sample [rad]
    #: Settings of the run, written to /diagnostics (e.g. delta_deg_s, epsilon_deg).
    settings: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def from_rows(cls, rows: list[dict[str, object]], settings: dict[str, str]) -> Trace:
        """A trace from per-period dicts with this class's field names."""
        names = ("t", "trunk_quat", "bench_quat", "strokes", "q", "dq", "tau", "command")
        arrays = {k: np.asarray([r[k] for r in rows], dtype=float) for k in names}
        return cls(**arrays, settings=dict(settings))
