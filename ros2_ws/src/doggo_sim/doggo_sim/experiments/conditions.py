"""Vibration conditions: the paper's Table 1 grid and the named real-robot settings.

A condition is a sine bench setting: phase rate delta, phase interval epsilon and, for the named
ones, its own stroke amplitude.  ``real10`` and ``real20`` are the paper's real-world runs
(Section 4.2, Table 4: motor period T = 10 s and 20 s, so delta = 360°/T), with the epsilon and
amplitude fitted so the platform's tilt reproduces the paper's measured PF row
(``bench/fit_real_conditions.py`` recomputes them; docs/actuator.md says how and what is left).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

# The paper's Table 4, which the named conditions are fitted to; its home is paper_data.
from doggo_sim.experiments.paper_data import (  # noqa: F401  (re-exported)
    PAPER_TABLE4,
    PAPER_TABLE4_ETA,
    PaperTiltRow,
)

#: The 18 conditions of the paper's Table 1.
PAPER_DELTAS = (50.0, 80.0, 100.0, 120.0, 160.0, 200.0)
PAPER_EPSILONS = (45.0, 90.0, 120.0)
PAPER_CONDITIONS = tuple((d, e) for d in PAPER_DELTAS for e in PAPER_EPSILONS)


@dataclass(frozen=True)
class Condition:
    """One sine bench setting; unpacks as ``(delta_deg_s, epsilon_deg)``."""

    delta_deg_s: float
    epsilon_deg: float
    amplitude_m: float | None = None  #: None: the calibrated default stroke
    name: str | None = None  #: set for the named conditions

    def __iter__(self) -> Iterator[float]:
        return iter((self.delta_deg_s, self.epsilon_deg))

    def key(self) -> tuple[float, float, float | None]:
        """What identifies the bench motion (for pairing runs of one condition)."""
        return (self.delta_deg_s, self.epsilon_deg, self.amplitude_m)


#: The named conditions (fitted by bench/fit_real_conditions.py to Table 4's PF rows).
NAMED_CONDITIONS: dict[str, Condition] = {
    "real10": Condition(36.0, 176.84, 0.02331, "real10"),
    "real20": Condition(18.0, 178.55, 0.02543, "real20"),
}


def parse_conditions(text: str) -> list[Condition]:
    """``"100:90,real10"``, ``"paper"`` (Table 1's 18) or ``"real"`` (both named ones)."""
    key = text.strip().lower()
    if key in ("paper", "all", "table1"):
        return [Condition(d, e) for d, e in PAPER_CONDITIONS]
    if key in ("real", "table4"):
        return list(NAMED_CONDITIONS.values())
    out = [_parse_one(item.strip()) for item in text.split(",") if item.strip()]
    if not out:
        raise ValueError("no conditions given")
    return out


def _parse_one(item: str) -> Condition:
    if item.lower() in NAMED_CONDITIONS:
        return NAMED_CONDITIONS[item.lower()]
    try:
        d, e = item.split(":")
        cond = Condition(float(d), float(e))
    except ValueError:
        raise ValueError(
            f"bad condition {item!r}: expected DELTA:EPSILON (e.g. 100:90) or one of "
            f"{sorted(NAMED_CONDITIONS)}"
        ) from None
    if not all(math.isfinite(v) and v >= 0 for v in cond):
        raise ValueError(f"bad condition {item!r}: values must be finite and >= 0")
    return cond


def as_condition(c: Condition | tuple[float, float]) -> Condition:
    """A Condition from a Condition or a (delta, epsilon) pair."""
    return c if isinstance(c, Condition) else Condition(float(c[0]), float(c[1]))
