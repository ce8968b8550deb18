"""The bounds every goal is planned within, shared by joint and Cartesian goals: they keep the
work of planning one bounded (seconds; no ROS imports)."""

import numpy as np

from .errors import GoalRejected


MIN_TIME_STEP = 0.5e-9
"""s: the shortest step between given times (and from 0 to the first): half the resolution of
time_from_start (1 ns), so that a step of 1 ns survives the rounding of sec + nanosec * 1e-9
(1e-13 s at 600 s). Shorter steps are no message's, and 1 / step^2 would leave floating
point."""


def check_times(times, max_duration, field="points[{}].time_from_start"):
    """Given times (N,) s, rising: steps of at least MIN_TIME_STEP (a point at 0 is the start),
    and a last time within max_duration (s): a plan lasts at least that long, so a longer one
    is too long before anything is planned. field: the name of time i, a format string."""
    steps = np.diff(times, prepend=0.0)
    first = 1 if times[0] == 0.0 else 0
    if steps[first:].min() < MIN_TIME_STEP:
        i = first + int(np.argmax(steps[first:] < MIN_TIME_STEP))
        after = f"{field.format(i - 1)} ({times[i - 1]:.9g} s)" if i else "the start (0 s)"
        raise GoalRejected("time_not_increasing", f"{field.format(i)}: {times[i]:.9g} s is "
                                                  f"{steps[i]:.3g} s after {after}, less than "
                                                  f"{MIN_TIME_STEP:g} s")
    if not times[-1] <= max_duration:
        raise GoalRejected("too_long", f"{field.format(len(times) - 1)}: {times[-1]:.6g} s is "
                                       f"longer than max_duration {max_duration:g} s")


def check_bounds(settings):
    """The bounds every goal is planned within (max_points >= 1, 0 < max_duration < inf), or
    ValueError naming the setting: planning work is bounded by them."""
    if not (isinstance(settings.max_points, (int, np.integer)) and settings.max_points >= 1):
        raise ValueError(f"max_points: {settings.max_points!r} must be an integer >= 1")
    if not 0 < settings.max_duration < np.inf:
        raise ValueError(f"max_duration: {settings.max_duration!r} s must be positive and "
                         f"finite")
