"""Tilts of a bag: theta_z of the bench and the trunk, their statistics and eta_PF.

theta_z is ``doggo_policy.metrics.tilt_from_quaternion`` (Eq. 5-8) of each orientation, and
eta_PF / eta_CG ``doggo_policy.metrics.eta_percent`` of the means (Eq. 11-12).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_policy.metrics import eta_percent, tilt_from_quaternion
from doggo_sim.rig_data.bag_reader import BagData, BagError, Series


def tilt_series(s: Series) -> np.ndarray:
    """theta_z [rad] of every orientation of an IMU series."""
    return np.array([tilt_from_quaternion(q) for q in s.values], dtype=float)


def analysis_window(bag: BagData, skip_s: float) -> tuple[float, float]:
    """From ``skip_s`` after both IMUs have started to the end of the shorter [s]."""
    imu, bench = bag.require("imu"), bag.require("bench_imu")
    start = max(imu.t[0], bench.t[0]) + skip_s
    end = min(imu.t[-1], bench.t[-1])
    if end - start <= 0.0:
        raise BagError(
            bag.path,
            f"nothing left after --skip-s {skip_s:g}: the IMUs overlap for "
            f"{max(0.0, end - start + skip_s):.2f} s",
        )
    return start, end


@dataclass(frozen=True)
class TiltStats:
    """min / mean / max theta_z over a window [rad], and the number of samples."""

    min: float
    mean: float
    max: float
    samples: int

    def as_deg(self) -> dict[str, Any]:
        return {
            "min_deg": float(np.degrees(self.min)),
            "mean_deg": float(np.degrees(self.mean)),
            "max_deg": float(np.degrees(self.max)),
            "samples": self.samples,
        }


def window_stats(s: Series, tilt: np.ndarray, window: tuple[float, float]) -> TiltStats:
    """TiltStats of the samples of ``s`` inside ``window``."""
    sel = (s.t >= window[0]) & (s.t <= window[1])
    v = tilt[sel]
    return TiltStats(float(v.min()), float(v.mean()), float(v.max()), int(v.size))


@dataclass(frozen=True)
class BagTilts:
    """The bench's and the trunk's theta_z over the analysis window of one bag."""

    window: tuple[float, float]
    bench: TiltStats
    robot: TiltStats
    series: dict[str, tuple[np.ndarray, np.ndarray]]  #: key -> (t [s], theta_z [rad])

    @property
    def eta_pf(self) -> float | None:
        """Eq. 11 [%]: the trunk against the bench of the same run."""
        return eta_percent(self.bench.mean, self.robot.mean)

    def as_json(self) -> dict[str, Any]:
        return {
            "window_s": list(self.window),
            "bench": self.bench.as_deg(),
            "robot": self.robot.as_deg(),
            "eta_pf_percent": self.eta_pf,
        }


def bag_tilts(bag: BagData, skip_s: float) -> BagTilts:
    """Tilts of ``bag`` over its window after ``skip_s``."""
    window = analysis_window(bag, skip_s)
    out: dict[str, TiltStats] = {}
    series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for key in ("bench_imu", "imu"):
        s = bag.require(key)
        try:
            tilt = tilt_series(s)
        except ValueError as exc:  # a zero or non-finite quaternion
            raise BagError(bag.path, f"bad orientation in {contract.topic(key)}: {exc}") from None
        out[key] = window_stats(s, tilt, window)
        series[key] = (s.t, tilt)
    return BagTilts(window, out["bench_imu"], out["imu"], series)
