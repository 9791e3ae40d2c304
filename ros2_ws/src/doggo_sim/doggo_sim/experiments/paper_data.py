"""The paper's published numbers, as data: Tables 1-5 and the fall tilts of Figs. 11-12.

Tables 1-3 are the paper's simulation; Tables 4 and 5 its real robot.  Keys are the
conditions ``(delta [deg/s], epsilon [deg])`` of Table 1 or the named conditions
(``real10``, ``real20``; :mod:`doggo_sim.experiments.conditions`).  The report puts our
numbers beside these.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperTiltRow:
    """min / mean / max theta_z [deg] of one group in one of the paper's tables."""

    min_deg: float
    mean_deg: float
    max_deg: float


#: Table 1 (simulation): mean theta_z [deg] of PF, CG, REF19, EG by (delta, epsilon).
PAPER_TABLE1: dict[tuple[int, int], dict[str, float]] = {
    (d, e): dict(zip(("PF", "CG", "REF19", "EG"), v, strict=True))
    for (d, e), v in {
        (50, 45): (4.11, 5.27, 2.21, 2.08),
        (50, 90): (5.45, 6.87, 3.20, 2.32),
        (50, 120): (6.94, 8.08, 3.69, 2.53),
        (80, 45): (4.01, 5.06, 2.75, 1.87),
        (80, 90): (5.34, 6.94, 3.07, 1.50),
        (80, 120): (6.70, 8.22, 3.72, 2.29),
        (100, 45): (4.01, 5.13, 2.52, 1.78),
        (100, 90): (5.25, 7.21, 3.02, 1.55),
        (100, 120): (6.59, 8.07, 4.08, 2.27),
        (120, 45): (3.74, 4.89, 2.38, 1.67),
        (120, 90): (5.74, 7.13, 3.27, 2.20),
        (120, 120): (6.63, 8.45, 3.87, 2.23),
        (160, 45): (4.03, 6.10, 3.17, 1.80),
        (160, 90): (6.38, 8.86, 4.25, 2.25),
        (160, 120): (6.69, 9.02, 3.83, 2.04),
        (200, 45): (3.72, 5.96, 2.53, 1.67),
        (200, 90): (6.39, 8.13, 3.55, 2.16),
        (200, 120): (6.75, 8.85, 3.99, 2.13),
    }.items()
}

#: Tables 2 (EG) and 3 (REF19), simulation, by (delta, epsilon): eta_PF, eta_CG of EG, then of
#: REF19 [%].
_TABLES_2_3: dict[tuple[int, int], tuple[float, float, float, float]] = {
    (50, 45): (49.37, 60.47, 46.33, 58.14),
    (50, 90): (57.47, 66.31, 41.20, 53.35),
    (50, 120): (63.58, 68.71, 46.19, 54.29),
    (80, 45): (53.49, 63.15, 31.32, 45.57),
    (80, 90): (71.89, 78.38, 42.45, 55.72),
    (80, 120): (65.85, 72.17, 44.41, 54.69),
    (100, 45): (55.52, 65.26, 37.07, 50.81),
    (100, 90): (70.54, 78.53, 42.41, 58.06),
    (100, 120): (65.56, 71.89, 38.15, 49.49),
    (120, 45): (55.32, 65.85, 36.30, 51.28),
    (120, 90): (61.72, 69.19, 42.96, 54.08),
    (120, 120): (66.36, 73.61, 41.60, 54.18),
    (160, 45): (55.32, 70.48, 31.23, 47.96),
    (160, 90): (64.70, 74.56, 33.33, 51.99),
    (160, 120): (69.46, 77.36, 42.81, 57.58),
    (200, 45): (55.18, 72.03, 32.02, 57.57),
    (200, 90): (66.21, 73.45, 44.46, 56.35),
    (200, 120): (68.48, 75.88, 40.92, 54.94),
}
#: Tables 2 and 3 by group: (eta_PF, eta_CG) [%] by (delta, epsilon).
PAPER_ETA: dict[str, dict[tuple[int, int], tuple[float, float]]] = {
    "EG": {cond: (v[0], v[1]) for cond, v in _TABLES_2_3.items()},
    "REF19": {cond: (v[2], v[3]) for cond, v in _TABLES_2_3.items()},
}

#: Table 4 (real world): PF, CG and EG tilt rows per motor period (real10: T = 10 s).
PAPER_TABLE4: dict[str, dict[str, PaperTiltRow]] = {
    "real10": {
        "PF": PaperTiltRow(0.34, 4.54, 8.56),
        "CG": PaperTiltRow(0.25, 5.12, 10.37),
        "EG": PaperTiltRow(0.06, 1.73, 4.01),
    },
    "real20": {
        "PF": PaperTiltRow(0.17, 4.94, 9.96),
        "CG": PaperTiltRow(0.04, 5.45, 11.43),
        "EG": PaperTiltRow(0.04, 2.08, 4.46),
    },
}

#: Table 4: EG's mean balance efficiencies (eta_PF, eta_CG) [%].
PAPER_TABLE4_ETA: dict[str, tuple[float, float]] = {
    "real10": (61.89, 66.21),
    "real20": (57.89, 61.83),
}

#: Table 5 (real robot, random Euler-angle bench): min, mean, max theta_z [deg], eta_PF [%].
PAPER_TABLE5: dict[str, tuple[float, float, float, float | None]] = {
    "PF": (0.02, 4.30, 9.30, None),
    "EG": (0.04, 1.84, 5.66, 57.27),
}

#: Figs. 11-12: bench tilt [deg] at which EG falls, by ramp rate [deg/s] (text of Sec. 4.1).
PAPER_FALL_TILT: dict[float, float] = {1.0: 33.0, 5.0: 25.0}


def paper_eta_pf_range(group: str) -> tuple[float, float]:
    """The smallest and largest eta_PF [%] of a group over the paper's Table 2 / 3."""
    values = [pf for pf, _ in PAPER_ETA[group].values()]
    return min(values), max(values)
