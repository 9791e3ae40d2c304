"""Re-reward a replay buffer's episode ends when a stage changes ``env.fall_penalty``.

``train --init-from`` carries the source run's replay buffer into the new stage.  Its
transitions hold the rewards of the source's config; where the new stage charges a different
fall penalty, the buffer's falls (SB3's ``dones`` that are not time-limit ``timeouts``) would
teach the critic the old price of a fall.  Every other term is left as it was recorded.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np


def charge_falls(buffer: Any, penalty_change: float) -> int:
    """Subtract ``penalty_change`` from the reward of every fall in an SB3 ``ReplayBuffer``
    (in place); return how many transitions were falls."""
    n = buffer.buffer_size if buffer.full else buffer.pos
    dones, timeouts = buffer.dones[:n], buffer.timeouts[:n]
    falls = (dones > 0) & ~(timeouts > 0)
    buffer.rewards[:n][falls] -= np.float32(penalty_change)
    return int(falls.sum())


def charge_falls_in_file(path: Path, penalty_change: float) -> int:
    """:func:`charge_falls` on a pickled buffer (SB3's ``save_replay_buffer`` format)."""
    with path.open("rb") as f:
        buffer = pickle.load(f)  # our own checkpoint, copied by init_from
    count = charge_falls(buffer, penalty_change)
    with path.open("wb") as f:
        pickle.dump(buffer, f)
    return count
