"""The gap between a recorded run (a bag) and its replay in the sim (a :class:`Trace`).

Sample k of the replay is at bag time ``t0 + trace.t[k]`` (``t0``: the first bench sample the
replay was driven from).  The recorded trunk tilt and joint positions are interpolated at those
times; the comparison skips the replay's first ``skip_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from doggo_policy.metrics import eta_percent, tilt_from_quaternion
from doggo_sim.rig_data.bag_reader import BagData, BagError
from doggo_sim.rig_data.trace import Trace

#: Largest lag searched for the best alignment [s].
MAX_LAG_S = 0.2


def _tilts(quats: np.ndarray) -> np.ndarray:
    return np.array([tilt_from_quaternion(q) for q in quats], dtype=float)


@dataclass(frozen=True)
class Recorded:
    """A bag's trunk tilt, bench tilt and joint positions as arrays over its receive times."""

    t_imu: np.ndarray
    tilt: np.ndarray
    t_bench: np.ndarray
    tilt_bench: np.ndarray
    t_joints: np.ndarray | None
    q: np.ndarray | None

    @classmethod
    def of(cls, bag: BagData) -> Recorded:
        imu, bench, js = bag.require("imu"), bag.require("bench_imu"), bag.get("joint_states")
        has_q = js is not None and len(js) > 1
        return cls(imu.t, _tilts(imu.values), bench.t, _tilts(bench.values),
                   js.t if has_q else None, js.values if has_q else None)  # type: ignore[union-attr]  # has_q: js is set  # fmt: skip


def _corr(a: np.ndarray, b: np.ndarray) -> float | None:
    if a.size < 3 or np.std(a) == 0 or np.std(b) == 0:
        return None
    return float(np.corrcoef(a, b)[0, 1])


def best_lag(rec: Recorded, t_bag: np.ndarray, sim_tilt: np.ndarray, dt: float) -> float:
    """The shift [s] of the recorded tilt that best correlates with the simulated one
    (positive: the recorded robot moves later than the simulated one)."""
    lags = np.arange(-round(MAX_LAG_S / dt), round(MAX_LAG_S / dt) + 1) * dt
    scores = [
        (_corr(np.interp(t_bag + lag, rec.t_imu, rec.tilt), sim_tilt) or -2.0) for lag in lags
    ]
    return float(lags[int(np.argmax(scores))])


def replay_gap(rec: Recorded, sim: Trace, t0: float, skip_s: float) -> dict[str, Any]:
    """theta_z RMS difference and correlation, eta_PF difference, joint RMS, best lag."""
    sel = sim.t >= skip_s
    t_bag = t0 + sim.t[sel]
    inside = t_bag <= rec.t_imu[-1]
    if np.count_nonzero(inside) < 3:
        raise BagError("replay", f"the replay overlaps the recording in {inside.sum()} samples")
    t_bag = t_bag[inside]
    sim_tilt = _tilts(sim.trunk_quat[sel][inside])
    sim_bench = _tilts(sim.bench_quat[sel][inside])
    rec_tilt = np.interp(t_bag, rec.t_imu, rec.tilt)
    rec_bench = np.interp(t_bag, rec.t_bench, rec.tilt_bench)
    out: dict[str, Any] = {
        "samples": int(t_bag.size),
        "tilt_rms_diff_rad": float(np.sqrt(np.mean((sim_tilt - rec_tilt) ** 2))),
        "tilt_correlation": _corr(rec_tilt, sim_tilt),
        "eta_pf_recorded_percent": eta_percent(float(rec_bench.mean()), float(rec_tilt.mean())),
        "eta_pf_sim_percent": eta_percent(float(sim_bench.mean()), float(sim_tilt.mean())),
        "best_lag_s": best_lag(rec, t_bag, sim_tilt, float(np.median(np.diff(sim.t)))),
        "joint_rms_rad": None,
    }
    a, b = out["eta_pf_recorded_percent"], out["eta_pf_sim_percent"]
    out["eta_pf_diff_pp"] = None if a is None or b is None else a - b
    if rec.q is not None and rec.t_joints is not None:
        q_rec = np.column_stack([np.interp(t_bag, rec.t_joints, rec.q[:, j]) for j in range(8)])
        out["joint_rms_rad"] = float(np.sqrt(np.nanmean((sim.q[sel][inside] - q_rec) ** 2)))
    return out


def gap_cost(gap: dict[str, Any]) -> float:
    """One number to minimise [rad]: the theta_z RMS difference plus the joint RMS."""
    return float(gap["tilt_rms_diff_rad"] + (gap["joint_rms_rad"] or 0.0))
