"""Fit the bench settings of the named conditions real10 / real20 to the paper's Table 4.

The paper's real bench ran its motors at period T = 10 s and 20 s (delta = 360 / T deg/s) at an
unstated phase interval and amplitude.  For a sine bench the ratio min / mean of the platform's
tilt depends on epsilon alone (small angles: the tilt vector traces an ellipse), and the mean
scales with the amplitude, so the fit solves min / mean for epsilon in (150, 180) deg by
bisection, then scales the amplitude to the mean.  Near 180 deg the ellipse is almost a line:
theta_z swings through zero twice per motor period, as the paper describes ("the variation
period of theta_z is approximately half of motor period T").  The max is then pi / 2 x the mean
at most, so the paper's max (1.9 and 2.0 x its mean) is not reachable by any sine setting; it
is printed as the residual.  Finally the sim's PF group is run at the fitted settings.

    . scripts/env.sh && python bench/fit_real_conditions.py [--duration-s 40]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from bench_driver.profiles import make_profile
from doggo_sim import cli
from doggo_sim.experiments.conditions import NAMED_CONDITIONS, PAPER_TABLE4, Condition


def tilt_stats(delta: float, eps: float, amp: float, samples: int = 4000) -> tuple[float, ...]:
    """min / mean / max theta_z [deg] of the commanded platform over one motor period."""
    p = make_profile(mode="sine", delta_deg_s=delta, epsilon_deg=eps, amplitude_m=amp)
    period = 360.0 / delta
    tilts = []
    for t in np.linspace(0.0, period, samples, endpoint=False):
        _, roll, pitch = p.pose(float(t))
        tilts.append(math.degrees(math.acos(math.cos(roll) * math.cos(pitch))))
    return min(tilts), float(np.mean(tilts)), max(tilts)


def fit(delta: float, target_min: float, target_mean: float) -> tuple[float, float]:
    """(epsilon [deg], amplitude [m]) giving the target min and mean tilt."""
    ratio = target_min / target_mean
    ref_amp = 0.02

    def excess(eps: float) -> float:
        lo, mean, _ = tilt_stats(delta, eps, ref_amp)
        return lo / mean - ratio

    a, b = 150.0, 179.999
    for _ in range(50):
        m = 0.5 * (a + b)
        a, b = (m, b) if (excess(m) > 0) == (excess(a) > 0) else (a, m)
    eps = 0.5 * (a + b)
    return eps, ref_amp * target_mean / tilt_stats(delta, eps, ref_amp)[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cli.add_duration(ap, 40.0, "sim PF run length [s]")
    args = ap.parse_args(argv)
    from doggo_sim.experiments.evaluate import evaluate

    for name, rows in PAPER_TABLE4.items():
        pf = rows["PF"]
        delta = NAMED_CONDITIONS[name].delta_deg_s
        eps, amp = fit(delta, pf.min_deg, pf.mean_deg)
        lo, mean, hi = tilt_stats(delta, eps, amp)
        shipped = NAMED_CONDITIONS[name]
        print(
            f"{name}: delta {delta:g} deg/s -> epsilon {eps:.2f} deg, amplitude {amp * 1000:.2f} mm"
            f" (shipped: {shipped.epsilon_deg:.2f} deg, {shipped.amplitude_m * 1000:.2f} mm)"
        )
        print(
            f"  commanded tilt min / mean / max {lo:.2f} / {mean:.2f} / {hi:.2f} deg, paper "
            f"{pf.min_deg} / {pf.mean_deg} / {pf.max_deg} (max {100 * (hi / pf.max_deg - 1):+.0f} %)"
        )
        r = evaluate([Condition(delta, eps, amp, name)], ["PF"], seconds=args.duration_s)[0]
        print(
            f"  sim PF: {r.min_tilt_deg:.2f} / {r.mean_tilt_deg:.2f} / {r.max_tilt_deg:.2f} deg "
            f"over {args.duration_s:g} s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
