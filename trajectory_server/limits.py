"""The robot's effective joint limits, as motion and cartesian planning take them. No ROS."""

from dataclasses import dataclass

import numpy as np

LIMIT_TOLERANCE = 1e-12
"""Relative: a peak within limit * (1 + LIMIT_TOLERANCE) keeps the limit (floating point)."""


@dataclass(frozen=True)
class Limits:
    """Effective per-joint limits (J,): position in rad, velocity rad/s, acceleration rad/s^2,
    jerk rad/s^3 (None: not bounded; jerk_limited needs it)."""
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray = None
