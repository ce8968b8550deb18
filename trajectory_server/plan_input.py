"""plan()'s input, checked: the first step of `interpolation.plan` (as ruckig checks its
InputParameter before calculating). Radians and seconds; numpy only.

`check_input` turns the arguments into a `PlanInput` of arrays of the right shapes, finite, with
positive limits (inf: unlimited), or raises TrajectoryError naming the field, knot, joint and
value. The methods' own needs (which of them take knot velocities, a start acceleration, ...)
are checked here too, so the later steps can trust what they read.
"""

import math
from dataclasses import dataclass

import numpy as np

from .errors import TrajectoryError
from .limits import LIMIT_TOLERANCE

METHODS = ("linear", "cubic", "spline", "quintic", "lspb", "jerk_limited")
MIN_STEP = 1e-12
"""s: the shortest segment of given times; 1 / h^2 of shorter ones can leave floating point."""
CORE_RANGE = (1e-12, 1e12)
"""The magnitudes plan() takes, in rad and s (`check_magnitudes`): positions, knot and start
velocities and accelerations at most 1e12, times up to 1e12 s (steps of at least MIN_STEP),
and max_velocity, max_acceleration and blend_acceleration within the range or inf. Beyond it
the formulas' squares and inverses leave floating point (a 1e154 rad move squared, a 1e200 s
segment's t^2, 1 / 1e-300 rad/s); within it a plan stretched to fit its limits lasts at most
~1e73 s a segment, its unit-form terms stay below ~1e61 and its peak ratios' squares below
~1e97, and segments beyond polynomial.LONG are computed in products that stay finite."""


@dataclass(slots=True)
class PlanInput:
    """plan()'s arguments after `check_input`. Radians and seconds.

    q (N, J) knots; steps (N-1,) the given times' durations, or None (times from the limits);
    v_max, a_max (J,) limits, inf where unlimited; blend (J,) LSPB's blend acceleration (None
    for the other methods); v_knots, a_knots (N, J) or None; v_start, a_start (J,), zeros when
    not given; moving, accelerating: a start velocity / acceleration was given and is not all 0;
    j_max (J,) jerk_limited's max_jerk (None for the other methods).
    """
    method: str
    q: np.ndarray
    steps: np.ndarray | None
    v_max: np.ndarray
    a_max: np.ndarray
    blend: np.ndarray | None
    blend_given: bool
    v_knots: np.ndarray | None
    a_knots: np.ndarray | None
    v_start: np.ndarray
    a_start: np.ndarray
    moving: bool
    accelerating: bool
    via_velocities: str
    pass_through: bool
    on_limit: str
    synchronize: bool
    j_max: np.ndarray | None

    @property
    def pinned(self):
        """The first knot is left moving or accelerating (a preemption's start state)."""
        return self.moving or self.accelerating


def check_input(positions, times, method, velocities, accelerations, via_velocities,
                blend_acceleration, pass_through, max_velocity, max_acceleration, on_limit,
                synchronize, start_velocity, start_acceleration, max_jerk):
    """plan()'s arguments (its docstring) -> PlanInput, or TrajectoryError for the first one
    that cannot be planned."""
    q = _knots(positions)
    n, j = q.shape
    if method not in METHODS:
        raise TrajectoryError(f"method: unknown interpolator {method!r}; use one of "
                              f"{', '.join(METHODS)}", field="method", value=method)
    if via_velocities not in ("heuristic", "zero"):
        raise TrajectoryError(f"via_velocities: {via_velocities!r} is neither 'heuristic' nor "
                              f"'zero'", field="via_velocities", value=via_velocities)
    if on_limit not in ("scale", "reject"):
        raise TrajectoryError(f"on_limit: {on_limit!r} is neither 'scale' nor 'reject'",
                              field="on_limit", value=on_limit)
    v_max = limit(max_velocity, j, "max_velocity")
    a_max = limit(max_acceleration, j, "max_acceleration")
    v_knots = _knot_values(velocities, q.shape, "velocities")
    a_knots = _knot_values(accelerations, q.shape, "accelerations")
    v_start = start_value(start_velocity, j, "start_velocity")
    a_start = start_value(start_acceleration, j, "start_acceleration")
    moving = start_velocity is not None and bool(v_start.any())
    accelerating = start_acceleration is not None and bool(a_start.any())
    _check_method_inputs(method, v_knots, a_knots, pass_through, moving, accelerating)
    blend = _blend_acceleration(blend_acceleration, a_max, j) if method == "lspb" else None
    if method != "jerk_limited":  # ruckig answers beyond the range itself (`jerk`)
        check_magnitudes(dict(positions=q, velocities=v_knots, accelerations=a_knots),
                         dict(start_velocity=(v_start, v_max) if moving else None,
                              start_acceleration=(a_start, a_max) if accelerating else None),
                         dict(max_velocity=None if max_velocity is None else v_max,
                              max_acceleration=None if max_acceleration is None else a_max,
                              blend_acceleration=None if blend_acceleration is None else blend))
    steps = None if times is None else _time_steps(times, n)
    j_max = limit(max_jerk, j, "max_jerk") if method == "jerk_limited" else None
    return PlanInput(method, q, steps, v_max, a_max, blend, blend_acceleration is not None,
                     v_knots, a_knots, v_start, a_start, moving, accelerating, via_velocities,
                     pass_through, on_limit, synchronize, j_max)


def limit(value, j, field):
    """(J,) limit from a scalar or (J,) array; None means unlimited (inf)."""
    if value is None:
        return np.full(j, np.inf)
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        v = np.full(j, float(v))
    if v.shape != (j,):
        raise TrajectoryError(f"{field}: expected one value or {j} (one per joint), got shape "
                              f"{v.shape}", field=field)
    if not v.min() > 0:  # NaN fails too
        k = int(np.argmax(~(v > 0)))
        raise TrajectoryError(f"{field}: joint {k}: {v[k]} must be positive (inf for unlimited)",
                              field=field, joint=k, value=float(v[k]))
    return v


def start_value(value, j, field):
    """(J,) start velocity or acceleration; None means 0."""
    if value is None:
        return np.zeros(j)
    v = np.asarray(value, dtype=float).reshape(-1) if np.ndim(value) else np.full(j, float(value))
    if v.shape != (j,):
        raise TrajectoryError(f"{field}: expected one value per joint ({j}), got shape {v.shape}",
                              field=field)
    _check_finite(v[None], field)
    return v


def check_magnitudes(knot_values, start_states, limits):
    """TrajectoryError for a number beyond CORE_RANGE, or a start state beyond its limit.

    knot_values {field: (N, J) or (J,) array, or None}: a magnitude above the range's top
    ("invalid_input"); limits {field: (J,), or None if not given}: one outside the range and
    not inf ("invalid_input"); start_states {field: ((J,) state, (J,) its limit), or None}:
    one above the top or its limit ("start_state": no stretch of time changes it, brake
    first). NaN and inf were refused before. Limits as Python floats: a few joints check
    faster so.
    """
    low, high = CORE_RANGE
    for field, values in knot_values.items():
        if values is not None and not np.abs(values).max() <= high:
            where = tuple(int(i) for i in np.argwhere(np.abs(values) > high)[0])
            knot, k = (None,) + where if values.ndim == 1 else where
            at = f"joint {k}" if knot is None else f"knot {knot}, joint {k}"
            raise TrajectoryError(f"{field}: {at}: {values[where]:.6g} is beyond the core's "
                                  f"range, magnitudes up to {high:g} (rad, s)", field=field,
                                  index=knot, joint=k, value=float(values[where]), limit=high)
    for field, limit in limits.items():  # None: not given (unlimited)
        each = () if limit is None else limit.tolist()
        if each and not (low <= min(each) and max(each) <= high):  # else: all within
            for k, value in enumerate(each):
                if not (low <= value <= high or value == math.inf):
                    raise TrajectoryError(
                        f"{field}: joint {k}: {value:.6g} is outside the core's range {low:g}.."
                        f"{high:g} (or inf for unlimited)", field=field, joint=k, value=value,
                        limit=low if value < low else high)
    for field, state_limit in start_states.items():
        if state_limit is None:
            continue
        state, limit = state_limit
        bound = np.minimum(limit * (1 + LIMIT_TOLERANCE), high)
        beyond = ~(np.abs(state) <= bound)
        if beyond.any():
            k = int(np.argmax(beyond))
            raise TrajectoryError(f"{field}: joint {k}: {state[k]:.6g} is beyond {bound[k]:.6g} "
                                  f"(its limit, or the core's range); no stretch of time changes "
                                  f"a start state: brake first", reason="start_state",
                                  field=field, joint=k, value=float(state[k]),
                                  limit=float(bound[k]))


def _knots(positions):
    q = np.asarray(positions, dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    if q.ndim != 2:
        raise TrajectoryError(f"positions: expected an (N, J) array, got shape {q.shape}",
                              field="positions")
    if q.shape[0] < 2:
        raise TrajectoryError(f"positions: need at least 2 knots (the start and a goal), got "
                              f"{q.shape[0]}", field="positions", value=q.shape[0])
    if q.shape[1] < 1:
        raise TrajectoryError("positions: no joints", field="positions")
    _check_finite(q, "positions")
    return q


def _check_finite(values, field):
    if math.isfinite(values.sum()):  # NaN or inf anywhere makes the sum NaN or inf
        return
    bad = np.argwhere(~np.isfinite(values))
    if len(bad):
        where = tuple(int(i) for i in bad[0])
        knot, joint = (where + (None,))[:2]
        at = f"knot {knot}" + (f", joint {joint}" if joint is not None else "")
        raise TrajectoryError(f"{field}: {at}: {values[where]} is not finite", field=field,
                              index=knot, joint=joint, value=float(values[where]))


def _time_steps(times, n):
    """The (N-1,) durations between the knot times, after checking them."""
    t = np.asarray(times, dtype=float)
    if t.shape != (n,):
        raise TrajectoryError(f"times: expected {n} values (one per knot), got shape {t.shape}",
                              field="times")
    steps = t[1:] - t[:-1]
    if t[0] == 0.0 and steps.min() >= MIN_STEP and t[-1] <= CORE_RANGE[1]:  # rising, in range
        return steps
    _check_finite(t, "times")
    if t[0] != 0.0:
        raise TrajectoryError(f"times: knot 0: must be 0 (the start), got {t[0]}", field="times",
                              index=0, value=float(t[0]))
    if not (steps > 0).all():
        i = int(np.argmax(steps <= 0)) + 1
        raise TrajectoryError(f"times: knot {i}: {t[i]} s is not after knot {i - 1} ({t[i - 1]} s);"
                              f" times must increase strictly", field="times", index=i,
                              value=float(t[i]))
    if not (steps >= MIN_STEP).all():
        i = int(np.argmax(steps < MIN_STEP)) + 1
        raise TrajectoryError(f"times: knot {i}: {steps[i - 1]:.3g} s after knot {i - 1}, less "
                              f"than {MIN_STEP:g} s", field="times", index=i, value=float(t[i]))
    if not t[-1] <= CORE_RANGE[1]:
        raise TrajectoryError(f"times: knot {n - 1}: {t[-1]:.6g} s is beyond the core's "
                              f"{CORE_RANGE[1]:g} s", reason="too_long", field="times",
                              index=n - 1, value=float(t[-1]), limit=CORE_RANGE[1])
    return steps


def _knot_values(values, shape, field):
    if values is None:
        return None
    v = np.asarray(values, dtype=float)
    if v.ndim == 1 and shape[1] == 1:
        v = v[:, None]
    if v.shape != shape:
        raise TrajectoryError(f"{field}: expected shape {shape} (knots, joints) like positions, got"
                              f" {v.shape}", field=field)
    _check_finite(v, field)
    return v


def _blend_acceleration(blend_acceleration, a_max, j):
    """LSPB's blend |acceleration| (J,): blend_acceleration, by default max_acceleration; above
    max_acceleration it is TrajectoryError "acceleration_limit"."""
    blend = a_max if blend_acceleration is None else limit(blend_acceleration, j,
                                                           "blend_acceleration")
    over = blend > a_max * (1 + LIMIT_TOLERANCE)
    if over.any():
        k = int(np.argmax(over))
        raise TrajectoryError(
            f"blend_acceleration: joint {k}: {blend[k]:.6g} rad/s^2 exceeds max_acceleration "
            f"{a_max[k]:.6g} rad/s^2", reason="acceleration_limit",
            field="blend_acceleration", joint=k, value=float(blend[k]), limit=float(a_max[k]))
    return blend


def _check_method_inputs(method, v_knots, a_knots, pass_through, moving, accelerating):
    if moving and method == "linear":
        raise TrajectoryError("start_velocity: not with method 'linear' (its velocity jumps at "
                              "the knots by design)", field="start_velocity")
    if accelerating and method not in ("quintic", "jerk_limited"):
        raise TrajectoryError(f"start_acceleration: only quintic and jerk_limited take one, not "
                              f"{method!r}", field="start_acceleration")
    if v_knots is not None and method in ("linear", "lspb"):
        raise TrajectoryError(f"velocities: method {method!r} does not take knot velocities",
                              field="velocities")
    if a_knots is not None and method not in ("quintic", "jerk_limited"):
        raise TrajectoryError(f"accelerations: method {method!r} does not take knot "
                              f"accelerations (only quintic and jerk_limited do)",
                              field="accelerations")
    if method == "spline" and v_knots is not None and np.any(v_knots[1:-1] != 0):
        i, k = (int(x) for x in np.argwhere(v_knots[1:-1] != 0)[0])
        raise TrajectoryError(f"velocities: knot {i + 1}, joint {k}: the spline sets interior "
                              f"velocities itself for continuous acceleration; give only the end "
                              f"rows (interior rows 0)", field="velocities", index=i + 1, joint=k)
    if pass_through and method != "lspb":
        raise TrajectoryError(f"pass_through: only for lspb (method {method!r} passes through "
                              f"every knot already)", field="pass_through")
