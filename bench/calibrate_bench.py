"""Calibrate the bench stroke amplitude to the paper's 5.25 deg mean tilt at (100 deg/s, 90 deg)
and print the mean tilt the same amplitude gives at all 18 conditions next to the paper's PF
column (Table 1), from the profile (kinematics) and from the simulated platform (physics).

    . scripts/env.sh && python bench/calibrate_bench.py
"""

from __future__ import annotations

import math

from bench_driver.profiles import DEFAULT_AMPLITUDE_M, make_profile
from doggo_policy.metrics import tilt_from_euler

PAPER_PF = {  # Table 1, mean theta_z of the platform [deg]
    (50, 45): 4.11,
    (50, 90): 5.45,
    (50, 120): 6.94,
    (80, 45): 4.01,
    (80, 90): 5.34,
    (80, 120): 6.70,
    (100, 45): 4.01,
    (100, 90): 5.25,
    (100, 120): 6.59,
    (120, 45): 3.74,
    (120, 90): 5.74,
    (120, 120): 6.63,
    (160, 45): 4.03,
    (160, 90): 6.38,
    (160, 120): 6.69,
    (200, 45): 3.72,
    (200, 90): 6.39,
    (200, 120): 6.75,
}


def profile_mean_tilt(amplitude: float, delta: float, eps: float, n: int = 3600) -> float:
    prof = make_profile(amplitude_m=amplitude, delta_deg_s=delta, epsilon_deg=eps)
    period = 360.0 / delta
    s = sum(tilt_from_euler(*prof.pose(period * i / n)[1:]) for i in range(n))
    return math.degrees(s / n)


def calibrate(target_deg: float = 5.25) -> float:
    lo, hi = 1e-4, 0.08
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if profile_mean_tilt(mid, 100.0, 90.0, 720) < target_deg:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def main() -> None:
    amp = calibrate()
    print(
        f"calibrated amplitude {amp * 1000:.3f} mm (profiles.DEFAULT_AMPLITUDE_M = "
        f"{DEFAULT_AMPLITUDE_M * 1000:.3f} mm)"
    )
    from doggo_sim.experiments.evaluate import PAPER_CONDITIONS, evaluate

    sim = {
        (r.delta_deg_s, r.epsilon_deg): r.mean_tilt_deg
        for r in evaluate(list(PAPER_CONDITIONS), ["PF"], seconds=36.0, progress=False)
    }
    print(f"{'delta':>6} {'eps':>5} {'paper PF':>9} {'profile':>9} {'sim PF':>9}")
    for d, e in PAPER_CONDITIONS:
        print(
            f"{d:6.0f} {e:5.0f} {PAPER_PF[(int(d), int(e))]:9.2f} "
            f"{profile_mean_tilt(DEFAULT_AMPLITUDE_M, d, e):9.2f} {sim[(d, e)]:9.2f}"
        )


if __name__ == "__main__":
    main()
