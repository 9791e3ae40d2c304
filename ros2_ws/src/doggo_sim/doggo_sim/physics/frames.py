"""Rotation matrices of world quaternions, with or without a PyBullet client."""

from __future__ import annotations

from typing import Any

import numpy as np


def rotation_matrix(quat: tuple[float, ...], bullet: Any = None) -> np.ndarray:
    """The 3 x 3 rotation of quaternion (x, y, z, w): PyBullet's own where a client is given
    (the PyBullet world's figures stay bit for bit), the same formula in numpy otherwise."""
    if bullet is not None:
        return np.array(bullet.getMatrixFromQuaternion(quat)).reshape(3, 3)
    x, y, z, w = quat
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
