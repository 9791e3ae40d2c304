"""Automatic disturbance curriculum (paper Section 2.2).

Schedule (documented in docs/simulation.md):

* A difficulty ``level`` in [0, 1] starts at ``start_level``.
* Each episode draws its disturbance from the level: stroke amplitude
  ``A = A0 * (amp_min + (amp_max - amp_min) * level)`` and, where ``spread`` is on, the phase
  rate and interval uniformly within ``delta * (1 +- delta_spread * level)`` and
  ``epsilon +- epsilon_spread_deg * level`` around the training condition.
* After an episode the level rises by ``step_up`` when the robot coped (did not fall and its
  episode eta_PF [%] reached ``promote_eta``), falls by ``step_down`` when it fell, and stays
  otherwise.
* All draws come from one ``random.Random(seed)``: the same seed and the same episode outcomes
  give the same schedule.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass


@dataclass(frozen=True)
class CurriculumConfig:
    """Settings of :class:`DisturbanceCurriculum`."""

    start_level: float = 0.2
    amp_min: float = 0.3
    amp_max: float = 1.3
    delta_spread: float = 0.6
    epsilon_spread_deg: float = 40.0
    promote_eta: float = 50.0  #: episode eta_PF [%] that raises the level
    step_up: float = 0.1
    step_down: float = 0.2

    def __post_init__(self) -> None:
        if not 0.0 <= self.start_level <= 1.0:
            raise ValueError("start_level must be in [0, 1]")
        if not 0.0 <= self.amp_min <= self.amp_max:
            raise ValueError("need 0 <= amp_min <= amp_max")
        for name in ("delta_spread", "epsilon_spread_deg", "step_up", "step_down"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"{name} must be >= 0")


@dataclass(frozen=True)
class EpisodeDisturbance:
    """What one episode's bench does."""

    amplitude_scale: float
    delta_deg_s: float
    epsilon_deg: float


class DisturbanceCurriculum:
    """Raises the disturbance by itself as the policy copes."""

    def __init__(self, cfg: CurriculumConfig | None = None, seed: int = 0) -> None:
        self.cfg = cfg or CurriculumConfig()
        self.level = self.cfg.start_level
        self.episodes = 0
        self._rng = random.Random(seed)

    def draw(self, delta_deg_s: float, epsilon_deg: float) -> EpisodeDisturbance:
        """Disturbance of the next episode around the training condition."""
        c, lv = self.cfg, self.level
        scale = c.amp_min + (c.amp_max - c.amp_min) * lv
        d = delta_deg_s * (1.0 + c.delta_spread * lv * self._rng.uniform(-1.0, 1.0))
        e = epsilon_deg + c.epsilon_spread_deg * lv * self._rng.uniform(-1.0, 1.0)
        return EpisodeDisturbance(scale, max(1.0, d), min(170.0, max(10.0, e)))

    def update(self, fell: bool, eta_pf: float | None) -> float:
        """Record an episode's outcome (``eta_pf`` in percent); returns the new level."""
        self.episodes += 1
        if fell:
            self.level = max(0.0, self.level - self.cfg.step_down)
        elif eta_pf is not None and eta_pf >= self.cfg.promote_eta:
            self.level = min(1.0, self.level + self.cfg.step_up)
        return self.level
