"""Step 1 of `interpolation.plan`: each segment's duration, given or the method's minimum from
the limits (as ruckig's step 1 finds each degree of freedom's minimum duration). Radians and
seconds; numpy only.

From rest, the exact rest-to-rest minimum of the method for the segment's slowest joint (the
formulas in `_rest_to_rest_durations`); from a moving start (a preemption), the first segment's
shortest monotone time from that state (`_durations_from_state`). Step 2 (`plan_fit`) then
stretches where the segments couple.
"""

import numpy as np

from . import lspb
from .errors import TrajectoryError
from .limits import LIMIT_TOLERANCE
from .polynomial import (cubic_durations_from_state, derivative, first_fitting,
                         lowest_on_interval, quintic_fits_from_state)

MIN_SEGMENT_DURATION = 1e-3
"""Seconds given to a segment in which no joint moves, when the times come from the limits."""
REST_TO_REST_PEAKS = {  # method: (peak velocity, peak acceleration) of a unit move in unit time
    "cubic": (1.5, 6.0),
    "spline": (1.5, 6.0),
    "quintic": (1.875, 10.0 / np.sqrt(3.0)),
}


def segment_durations(plan_input):
    """The durations (N-1, J) s of the segments, or (N-1, 1) alike for every joint: the given
    times' steps, or the method's minimum from the limits (`_durations_from_limits`; from a
    moving start, the first segment's from that state, `_durations_from_state`)."""
    p = plan_input
    if p.steps is not None:
        return p.steps[:, None]  # the same for every joint
    a_max = p.blend if p.method == "lspb" else p.a_max
    durations = _durations_from_limits(p.method, p.q, p.v_max, a_max, p.synchronize)
    if p.pinned:
        durations = _durations_from_state(p.method, p.q, durations, p.v_max, a_max, p.v_start,
                                          p.a_start, p.synchronize)
    return durations


def _durations_from_limits(method, q, v_max, a_max, synchronize):
    """Per-segment rest-to-rest minimum durations (N-1, J) of each joint, or (N-1, 1) of the
    slowest."""
    if v_max.min() == np.inf:
        raise TrajectoryError("max_velocity: times=None needs velocity limits to take the time "
                              "from", reason="missing_limit", field="max_velocity")
    if method != "linear" and a_max.min() == np.inf:
        field = "max_acceleration (or blend_acceleration)" if method == "lspb" else \
            "max_acceleration"
        raise TrajectoryError(f"{field}: times=None with method {method!r} needs acceleration "
                              f"limits to take the time from", reason="missing_limit",
                              field="max_acceleration")
    d = np.abs(q[1:] - q[:-1])
    h = _rest_to_rest_durations(method, d, v_max, a_max)
    if synchronize:  # the same for every joint: the slowest's
        h = _row_max(h)[:, None]
    if not h.min() > 0:  # a segment without a time (0, or NaN): does a joint move in it?
        unbounded = (d > 0) & ~(h > 0)
        if unbounded.any():
            i, k = (int(x) for x in np.argwhere(unbounded)[0])
            raise TrajectoryError(f"max_velocity: segment {i}, joint {k}: times=None needs a "
                                  f"finite limit to time a joint that moves",
                                  reason="missing_limit", field="max_velocity", index=i, joint=k)
    return np.maximum(h, MIN_SEGMENT_DURATION)


def _row_max(values):
    """The largest of each row of (N-1, J) values, (N-1,)."""
    # Over a transposed copy: numpy reduces long contiguous rows much faster than (N-1, J)'s
    # short ones (~2 us, not ~5, for 99 x 7).
    return values.T.copy().max(axis=0)


def _rest_to_rest_durations(method, d, v_max, a_max):
    """The method's minimum durations (s) for distances d (rad) from rest to rest (the module
    docstring's formulas); d = 0 gives 0."""
    if method == "linear":
        return d / v_max
    if method == "lspb":
        # Triangular, 2 sqrt(d / a), up to d* = v^2 / a, where it reaches v; past d* it cruises
        # at v for the rest: d / v + v / a = 2 sqrt(d* / a) + (d - d*) / v, so in one formula
        # h = 2 sqrt(min(d, d*) / a) + max(d - d*, 0) / v.
        with np.errstate(invalid="ignore"):  # inf / inf for a joint with neither limit
            reach = v_max * v_max / a_max  # d*; fmin and fmax below skip its NaN
        h = np.sqrt(np.fmin(d, reach) * (4.0 / a_max))
        h += np.fmax(d - reach, 0.0) / v_max
        return h
    peak_v, peak_a = REST_TO_REST_PEAKS[method]  # d = 0 gives 0 (the limits are positive)
    return np.maximum(peak_v * d / v_max, np.sqrt(peak_a * d / a_max))


def _durations_from_state(method, q, durations, v_max, a_max, v_start, a_start, synchronize):
    """times=None from a moving start (a preemption): `durations` (N-1, J or 1), the rest-to-rest
    ones, with the first segment's replaced by the shortest in which the family's profile from
    the start state to rest at q_1 keeps the limits and is monotone (no reversal, no pass
    beyond q_1). a_max: LSPB's blend acceleration.

    Per joint, toward the first knot (`_toward_first_knot`, which refuses the states that must
    reverse or overshoot), with d = |q_1 - q_0|, speed u and acceleration w toward it:
    * lspb: the trapezoid (or triangle) from u, `lspb.fastest_from_state`; every longer T
      works too (`lspb.blends_from_state`), so synchronized it is the slowest joint's.
    * cubic, spline: the interval of `cubic_durations_from_state` (T <= 3d/u keeps it monotone);
      synchronized, the largest lower end if it is below every upper end.
    * quintic: `first_fitting` of `quintic_fits_from_state`, from the trapezoid's T (no profile
      within the limits is faster) up to where a necessary condition fails (`_quintic_bound`).
    Every T is at least MIN_SEGMENT_DURATION. No T that fits (every joint's, if synchronized):
    TrajectoryError "start_state", brake first. An infinite limit is unlimited, but for LSPB's
    blends (TrajectoryError "missing_limit").
    """
    if method == "lspb" and not a_max.max() < np.inf:
        k = int(np.argmax(~(a_max < np.inf)))
        raise TrajectoryError(f"max_acceleration (or blend_acceleration): joint {k}: lspb from "
                              f"a moving start timed from the limits needs its blends' "
                              f"acceleration", reason="missing_limit", field="max_acceleration",
                              joint=k)
    d, u, w = _toward_first_knot(q, v_start, a_start, v_max, a_max)
    still = (u == 0) & (w == 0)
    if method == "lspb":
        lower, upper = lspb.fastest_from_state(d, u, v_max, a_max), np.full(len(d), np.inf)
    elif method == "quintic":
        lower = np.where(still, _rest_to_rest_durations(method, d, v_max, a_max),
                         lspb.fastest_from_state(d, u, v_max, a_max))
        upper = np.where(still, np.inf, _quintic_bound(d, u, w))
    else:
        lower, upper = cubic_durations_from_state(d, u, v_max, a_max)
        lower, upper = np.where(d > 0, lower, 0.0), np.where(d > 0, upper, np.inf)
    if synchronize:
        lower, upper = np.full(1, lower.max()), np.full(1, upper.min())
    # At least MIN_SEGMENT_DURATION, as every segment timed from the limits; a state whose
    # monotone window closes before (a joint at speed next to its knot, huge accelerations)
    # brakes first too.
    lower = np.maximum(lower, MIN_SEGMENT_DURATION)
    if method == "quintic" and not still.all():
        search = np.flatnonzero(~still) if not synchronize else np.zeros(1, dtype=int)
        columns = np.arange(len(d)) if synchronize else search

        def fits(T):
            """Durations (K, joints searched) s -> whether they fit (all joints, if
            synchronized)."""
            ok = quintic_fits_from_state(d[columns], u[columns], w[columns], v_max[columns],
                                         a_max[columns], T)
            return ok.all(axis=1, keepdims=True) if synchronize else ok

        found = np.ones(len(lower), dtype=bool)
        bounded = lower[search] <= upper[search]
        lower[search], found[search] = first_fitting(
            fits, lower[search], np.where(bounded, upper[search], lower[search]))
        found[search] &= bounded
    else:
        found = lower <= upper * (1 + LIMIT_TOLERANCE)
    if not found.all():
        k = None if synchronize else int(np.argmin(found))
        raise TrajectoryError(
            f"start_velocity: no {method} plan from the moving state (velocity "
            f"{np.round(v_start, 6).tolist()} rad/s, acceleration {np.round(a_start, 6).tolist()} "
            f"rad/s^2) reaches its first knot within the limits without reversing or passing it"
            f"{' with all joints at once' if k is None else f' (joint {k})'}; brake first",
            reason="start_state", field="start_velocity", joint=k)
    durations = durations.copy()
    durations[0] = lower
    return durations


MOVING_RANGE = (1e-100, 1e100)
"""Planned from a moving start, every distance, velocity, acceleration and limit is 0 (limits:
inf) or its magnitude within this range (rad, s), where the closed forms' squares neither
overflow nor underflow; beyond it the joints brake first (TrajectoryError "start_state")."""


def _toward_first_knot(q, v_start, a_start, v_max, a_max):
    """Each joint's distance d = |q_1 - q_0|, speed u and acceleration w toward its first knot
    (SGN(q_1 - q_0) times the start's), (J,) each.

    TrajectoryError "start_state" for a joint that cannot reach its knot monotonically within
    the limits whatever the profile: moving away (u < 0, or u = 0 accelerating away), moving at
    the knot itself, beyond max_velocity or max_acceleration, or too fast to stop before it,
    u^2 > 2 a_max d (the brake's distance beyond the knot); or one with numbers beyond
    MOVING_RANGE.
    """
    dq = q[1] - q[0]
    sign = np.where(dq < 0, -1.0, 1.0)
    d, u, w = np.abs(dq), sign * v_start, sign * a_start
    low, high = MOVING_RANGE
    magnitudes = np.abs(np.stack([dq, v_start, a_start, v_max, a_max]))
    magnitudes[3:][magnitudes[3:] == np.inf] = 1.0  # an unlimited joint
    with np.errstate(over="ignore", invalid="ignore"):  # beyond the range: refused first
        checks = ((u < 0) | ((u == 0) & (w < 0)), (d == 0) & ((u != 0) | (w != 0)),
                  ((magnitudes > 0) & (magnitudes < low) | ~(magnitudes <= high)).any(axis=0),
                  (u > v_max * (1 + LIMIT_TOLERANCE)) |
                  (np.abs(w) > a_max * (1 + LIMIT_TOLERANCE)),
                  u * u > 2.0 * a_max * d * (1 + LIMIT_TOLERANCE))
    whys = ("moves away from it (it must reverse)", "moves while at it (it must pass it)",
            f"has a number beyond {low:g}..{high:g} (rad, s) in its state, distance or limits",
            "is beyond max_velocity or max_acceleration",
            "cannot stop before it at max_acceleration (it must pass it)")
    for bad, why in zip(checks, whys):
        if bad.any():
            k = int(np.argmax(bad))
            raise TrajectoryError(
                f"start_velocity: joint {k} (velocity {v_start[k]:.6g} rad/s, acceleration "
                f"{a_start[k]:.6g} rad/s^2, {d[k]:.6g} rad from its first knot) {why}; "
                f"brake first", reason="start_state", field="start_velocity", joint=k,
                value=float(v_start[k]))
    return d, u, w


def _quintic_bound(d, u, w):
    """A duration (J,) s beyond which the quintic from (u > 0 or w > 0, w) toward d to rest
    (`quintic_fits_from_state`) is no longer monotone from the first on: r(1) = 30d - 12uT -
    1.5wT^2 >= 0 for w >= 0, T <= 60d / (12u + sqrt(144u^2 + 180wd)) (2.5d/u for w = 0); for
    w < 0, r(0.2) = 1.2d + 0.8uT + 0.1wT^2 >= 0, T <= (0.8u + sqrt(0.64u^2 + 0.48|w|d)) / 0.2|w|.
    Both fall for every longer T (concave in T, positive at 0): the end of the search."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(w >= 0, 60.0 * d / (12.0 * u + np.sqrt(144.0 * u * u + 180.0 * w * d)),
                        (0.8 * u + np.sqrt(0.64 * u * u - 0.48 * w * d)) / (-0.2 * w))




def raise_if_first_segment_turns(trajectory, q, method, v_max):
    """TrajectoryError "start_state" if, from a moving start timed from the limits, a joint's
    velocity turns against its first knot in the first segment, where that segment could be
    monotone: the fitted stretch (several knots couple) may take it past the monotone bound of
    `_durations_from_state`. Exact: the lowest SGN(q_1 - q_0) v on the first polynomial piece
    (`lowest_on_interval`); LSPB: the slope of its first linear part (its first blend runs
    from v0 to it). A spline whose velocity at q_1 points back must pass q_1: not checked.
    Two knots that were not stretched are monotone by construction."""
    if len(q) == 2 and trajectory.time_scale == 1.0:
        return
    sign = np.sign(q[1] - q[0])
    for k in np.flatnonzero(sign).tolist():
        breaks, coefficients = trajectory.polynomials(k)
        velocity = sign[k] * derivative(coefficients[0 if method != "lspb" else 1])
        h = breaks[1] - breaks[0]
        if method != "lspb" and sum(velocity * h ** np.arange(len(velocity))) < 0:
            continue  # the spline's own
        lowest = velocity[0] if method == "lspb" else lowest_on_interval(velocity, h)
        if lowest < -LIMIT_TOLERANCE * v_max[k]:
            raise TrajectoryError(
                f"start_velocity: joint {k}: with the times the limits give the knots after it, "
                f"its velocity turns in the first segment ({lowest * sign[k]:.6g} rad/s against "
                f"its way to knot 1); brake first", reason="start_state", field="start_velocity",
                joint=k, value=float(lowest * sign[k]))

