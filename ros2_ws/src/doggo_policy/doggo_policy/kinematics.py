"""Five-bar leg kinematics of Stanford Doggo, in the contract's angles.

The leg coordinates follow the Nate711/Doggo firmware (src/position_control.cpp); see
docs/hardware.md.

All functions take link-side joint angles of the contract (zero = upper links horizontal,
positive about the trunk's -y axis) and return leg-plane coordinates: x forward, z up, metres,
relative to the hip.
"""

from __future__ import annotations

import math

from doggo_policy.contract import LOWER_LINK_M, UPPER_LINK_M


def motors_to_leg(m_alpha: float, m_beta: float) -> tuple[float, float]:
    """Joint angles -> (theta, gamma): virtual leg angle and half-angle [rad]."""
    alpha = m_alpha + math.pi / 2.0
    beta = m_beta - math.pi / 2.0
    return (alpha + beta) / 2.0, (alpha - beta) / 2.0


def leg_to_motors(theta: float, gamma: float) -> tuple[float, float]:
    """(theta, gamma) -> joint angles (m_alpha, m_beta) [rad]."""
    return theta + gamma - math.pi / 2.0, theta - gamma + math.pi / 2.0


def leg_length(gamma: float, l1: float = UPPER_LINK_M, l2: float = LOWER_LINK_M) -> float:
    """Hip-to-foot distance for half-angle gamma [m]."""
    s = l1 * math.sin(gamma)
    return l1 * math.cos(gamma) + math.sqrt(l2 * l2 - s * s)


def gamma_for_length(length: float, l1: float = UPPER_LINK_M, l2: float = LOWER_LINK_M) -> float:
    """Inverse of :func:`leg_length` (law of cosines); ValueError outside the workspace."""
    if not (l2 - l1) < length < (l1 + l2):
        raise ValueError(f"leg length {length:.4f} m outside ({l2 - l1:.3f}, {l1 + l2:.3f})")
    cos_g = (l1 * l1 + length * length - l2 * l2) / (2.0 * l1 * length)
    return math.acos(max(-1.0, min(1.0, cos_g)))


def foot_position(m_alpha: float, m_beta: float) -> tuple[float, float]:
    """Forward kinematics: foot (x forward, z up) relative to the hip [m]."""
    theta, gamma = motors_to_leg(m_alpha, m_beta)
    length = leg_length(gamma)
    return length * math.sin(theta), -length * math.cos(theta)


def inverse_kinematics(x: float, z: float) -> tuple[float, float]:
    """Inverse kinematics: foot (x forward, z up, z < 0) -> joint angles (m_alpha, m_beta)."""
    length = math.hypot(x, z)
    theta = math.atan2(x, -z)
    return leg_to_motors(theta, gamma_for_length(length))


def knee_positions(
    m_alpha: float, m_beta: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Knee points of the alpha and beta upper links (x forward, z up) [m]."""
    alpha = m_alpha + math.pi / 2.0
    beta = m_beta - math.pi / 2.0
    return (
        (UPPER_LINK_M * math.sin(alpha), -UPPER_LINK_M * math.cos(alpha)),
        (UPPER_LINK_M * math.sin(beta), -UPPER_LINK_M * math.cos(beta)),
    )
