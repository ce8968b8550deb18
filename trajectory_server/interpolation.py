"""plan(): waypoints and durations -> a smooth joint trajectory that respects velocity and
acceleration limits. The one place where interpolation happens; numpy and scipy only.

Units: radians and seconds (the core itself would work in any consistent units).

Timing
------
* ``times`` given: the knots are reached at those times. If a limit is exceeded anywhere (the
  exact peaks inside every segment are checked, not only the knots), ``on_limit="reject"`` raises
  and ``on_limit="scale"`` stretches the time *uniformly* by the smallest factor k that fits
  (``Trajectory.time_scale``); given knot velocities become v/k and accelerations a/k^2, so the
  path keeps its shape. For the polynomial methods the peaks then scale exactly as 1/k and 1/k^2,
  so k = max(peak_v / v_max, sqrt(peak_a / a_max)) in one step, applied to the segments' durations
  (h -> k h, their unit form in x = t/h kept) instead of planning again; LSPB keeps its blend
  acceleration, so k is found by a short fixed-point iteration. LSPB blends that do not fit the
  given times raise (naming the smallest acceleration that fits) when blend_acceleration was
  given, or with on_limit="reject"; when they run at max_acceleration, "scale" stretches the time
  to fit them.
* ``times=None``: each segment starts from the exact rest-to-rest minimum time of the method for
  its slowest joint (linear: d/v; cubic and spline: max(1.5 d/v, sqrt(6 d/a)); quintic:
  max(1.875 d/v, sqrt((10/sqrt 3) d/a)); LSPB: d/v + v/a, or 2 sqrt(d/a) when it cannot reach v).
  Where the segments couple (via velocities that are not zero, the spline, LSPB blends), the
  whole trajectory is then stretched uniformly, as above, until every limit holds. For two knots,
  and for stop-at-every-knot timing, the result is the exact minimum. A segment in which no joint
  moves lasts MIN_SEGMENT_DURATION.
* ``times=None`` from a moving start (``start_velocity``/``start_acceleration``): the first
  segment lasts the shortest time in which the method's profile from that state to rest at the
  first knot keeps the limits and neither reverses nor passes the knot (`_durations_from_state`:
  LSPB the trapezoid from v0, cubic and spline T <= 3 d/v0 and the limits in closed form,
  quintic by an exact search); a state that must reverse or overshoot raises "start_state"
  (brake first). Plans from rest are unchanged.
* ``method="jerk_limited"`` is timed by ruckig instead, segment by segment (`jerk`): the
  shortest time under the velocity, acceleration and jerk limits, or the given times where
  they allow.
* ``synchronize=True`` is the lecture's normalized movement: one set of knot times for all joints,
  set by the slowest. ``synchronize=False`` is its non-normalized movement: each joint gets its
  own knot times (and its own stretch), arrives on its own and holds; ``duration`` is the longest.

Limits hold to a relative 1e-12 (floating point); an infinite limit means unlimited.
"""

import math
from functools import cached_property

import numpy as np

from . import lspb
from .errors import TrajectoryError
from .polynomial import (PiecewisePolynomial, cubic_durations_from_state, derivative,
                         derivative_bounds, first_fitting, hermite_segments,
                         heuristic_via_velocities, largest_peaks, lowest_on_interval,
                         quintic_fits_from_state, spline_via_velocities, time_coefficients)

__all__ = ["plan", "stop", "Trajectory", "TrajectoryError", "METHODS"]

METHODS = ("linear", "cubic", "spline", "quintic", "lspb", "jerk_limited")
MIN_SEGMENT_DURATION = 1e-3
"""Seconds given to a segment in which no joint moves, when the times come from the limits."""
DEFAULT_BLEND_FACTOR = 1.5
"""LSPB with neither blend_acceleration nor max_acceleration: each joint blends at this multiple
of the smallest acceleration with which its blends fit the given times."""
_LIMIT_TOLERANCE = 1e-12
_MIN_STEP = 1e-12
"""s: the shortest segment of given times; 1 / h^2 of shorter ones can leave floating point."""
_MAX_STRETCH_ITERATIONS = 100
_MAX_TIME_SCALE = 1e3
_REST_TO_REST_PEAKS = {  # method: (peak velocity, peak acceleration) of a unit move in unit time
    "cubic": (1.5, 6.0),
    "spline": (1.5, 6.0),
    "quintic": (1.875, 10.0 / np.sqrt(3.0)),
}


class Trajectory:
    """A planned trajectory of J joints. Radians and seconds.

    duration: seconds until the last joint arrives. time_scale: 1.0, or the uniform stretch that
    on_limit="scale" (or the limit fit of times=None with coupled segments) applied; with
    synchronize=False, the largest of the joints'. knot_times (N', J): when each joint passes
    each knot (N' = 2N-2 with LSPB pseudo via points, whose original waypoints are reached at
    their own given times). peak_velocity, peak_acceleration (J,): the exact peaks of |qd| and
    |qdd|.
    """

    def __init__(self, method, polynomial, knot_positions, knot_times, time_scale):
        self.method = method
        self._polynomial = polynomial
        self.knot_positions = knot_positions
        self.knot_times = knot_times
        self.time_scale = time_scale
        self.duration = float(knot_times[-1].max())

    @cached_property
    def _peaks(self):
        return self._polynomial.peaks()

    @property
    def peak_velocity(self):
        return self._peaks[0]

    @property
    def peak_acceleration(self):
        return self._peaks[1]

    def position_bounds(self):
        """(lowest, highest) (J,): bounds on each joint's position at any time, in radians."""
        return self._polynomial.position_bounds()

    def sample(self, t):
        """Position, velocity and acceleration at times t (K,) seconds, each (K, J).

        Before 0: the start state. At a joint's arrival (``duration`` when synchronized): the
        end state as planned (the last polynomial's end value, a given end velocity or
        acceleration included); after it, its final position, velocity 0, acceleration 0.
        """
        out = self._polynomial.sample(np.atleast_1d(np.asarray(t, dtype=float)))
        return out[:, 0], out[:, 1], out[:, 2]

    def polynomials(self, joint):
        """(breaks (M+1,), coefficients (M, D+1)) of one joint's position: on [breaks[m],
        breaks[m+1]] it is sum_k coefficients[m, k] (t - breaks[m])**k. The breaks are the
        joint's own where the joints' differ (LSPB blends, synchronize=False)."""
        breaks = self._polynomial.breaks
        return breaks if breaks.ndim == 1 else breaks[joint], self._polynomial.position[:, joint, :]


def plan(positions, times=None, method="quintic", velocities=None, accelerations=None,
         via_velocities="heuristic", blend_acceleration=None, pass_through=False,
         max_velocity=None, max_acceleration=None, on_limit="scale", synchronize=True,
         start_velocity=None, start_acceleration=None, max_jerk=None):
    """Plan a trajectory through knots. Radians and seconds.

    positions (N, J), N >= 2 knots, the start first (a 1-D array is one joint). times (N,)
    time_from_start, from 0, strictly increasing, or None to take the times from the limits.
    method: "linear" (velocity piecewise constant, discontinuous at the knots; acceleration
    reported as 0), "cubic" (a cubic per segment, position and velocity at both ends), "spline"
    (cubic spline, continuous acceleration, clamped end velocities), "quintic" (position, velocity
    and acceleration at both ends), "lspb" (linear segments with parabolic blends) or
    "jerk_limited" (time-optimal under max_velocity, max_acceleration and max_jerk, all three
    needed, per segment from its start state to the next knot's: `jerk`).
    velocities (N, J): knot velocities (cubic, quintic, jerk_limited; for spline only the end
    rows, the interior rows must be 0). Without them the ends are at rest and the via velocities
    are the lecture's heuristic ("heuristic") or 0 ("zero"). accelerations (N, J): knot
    accelerations (quintic, jerk_limited; otherwise 0). blend_acceleration: LSPB |acceleration|
    (J,) or scalar, default max_acceleration, else DEFAULT_BLEND_FACTOR times the smallest that
    fits. pass_through: LSPB pseudo via points so that every waypoint is reached exactly at its
    own time. max_velocity, max_acceleration: (J,) or scalar limits, None or inf for unlimited.
    on_limit: "scale" or "reject" (given times only). synchronize: all joints start and stop
    together. See the module docstring for the timing.
    start_velocity (J,) rad/s, start_acceleration (J,) rad/s^2: the state the first knot is left
    in, e.g. that of a running trajectory being replaced. They replace velocities[0] and
    accelerations[0], and being physical they are not scaled by a stretch of time. Velocity:
    cubic, spline, quintic, jerk_limited and lspb (its first blend starts from it; with given
    times two knots get a midpoint knot for that); acceleration: quintic and jerk_limited. If no
    stretch of time lets the limits hold from that state (say at full speed with the
    acceleration pointing outward), or, with times=None, no profile of the method reaches the
    first knot within the limits without reversing or passing it (see the module docstring),
    TrajectoryError with reason "start_state" is raised: brake first (`stop`).
    max_jerk: (J,) or scalar rad/s^3, jerk_limited only (the other methods do not bound jerk).
    Raises TrajectoryError for input that cannot be planned.
    """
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
    v_max = _limit(max_velocity, j, "max_velocity")
    a_max = _limit(max_acceleration, j, "max_acceleration")
    v_knots = _knot_values(velocities, q.shape, "velocities")
    a_knots = _knot_values(accelerations, q.shape, "accelerations")
    v_start = _start_value(start_velocity, j, "start_velocity")
    a_start = _start_value(start_acceleration, j, "start_acceleration")
    moving = start_velocity is not None and bool(v_start.any())
    accelerating = start_acceleration is not None and bool(a_start.any())
    _check_method_inputs(method, v_knots, a_knots, pass_through, moving, accelerating)
    pinned = moving or accelerating
    if method == "jerk_limited":
        from . import jerk  # not at the top: jerk builds on this module's Trajectory
        return jerk.plan(q, None if times is None else _time_steps(times, n), v_max, a_max,
                         _limit(max_jerk, j, "max_jerk"), v_knots, a_knots, via_velocities,
                         v_start if moving else None, a_start if accelerating else None,
                         on_limit, synchronize)

    blend = None
    if method == "lspb":
        blend = a_max if blend_acceleration is None else _limit(blend_acceleration, j,
                                                                "blend_acceleration")
        over = blend > a_max * (1 + _LIMIT_TOLERANCE)
        if over.any():
            k = int(np.argmax(over))
            raise TrajectoryError(
                f"blend_acceleration: joint {k}: {blend[k]:.6g} rad/s^2 exceeds max_acceleration "
                f"{a_max[k]:.6g} rad/s^2", reason="acceleration_limit",
                field="blend_acceleration", joint=k, value=float(blend[k]), limit=float(a_max[k]))

    if times is None:
        durations = _durations_from_limits(method, q, v_max, blend if method == "lspb" else a_max,
                                           synchronize)
        if pinned:
            durations = _durations_from_state(method, q, durations, v_max,
                                              blend if method == "lspb" else a_max, v_start,
                                              a_start, synchronize)
    else:
        durations = _time_steps(times, n)[:, None]  # the same for every joint

    build = _LSPB(q, blend, pass_through, via_velocities, v_start, times is None) \
        if method == "lspb" else \
        _Polynomial(method, q, v_knots, a_knots, via_velocities, v_start if moving else None,
                    a_start if accelerating else None, rest_to_rest_ties=times is None,
                    shared_times=synchronize)
    stretch_blends = times is None or (blend_acceleration is None and on_limit == "scale")

    def fits(scale):
        candidate = build(durations * scale, scale)
        ratio = _stretch_ratio(candidate, v_max, a_max, stretch_blends, synchronize)
        return candidate, ratio, ratio <= 1 + _LIMIT_TOLERANCE  # all alike if synchronize

    scale, misfit = np.ones(j), np.zeros(j)  # misfit: the largest scale known not to fit
    for _ in range(_MAX_STRETCH_ITERATIONS):
        candidate, ratio, ok = fits(scale)
        if ok.all():
            break
        if times is not None and on_limit == "reject":
            _raise_limit(candidate, v_max, a_max)
        if method != "lspb" and not pinned:
            # Peaks shrink exactly as 1/k and 1/k^2: the ratio is the stretch.
            scale = ratio if synchronize else np.where(ok, 1.0, ratio)  # one value if synchronized
            # One stretch for all joints as a number: numpy broadcasts (J,) over (N-1, J) slowly.
            candidate = candidate.stretched(scale[0] if synchronize else scale)
            break
        misfit = np.where(ok, misfit, scale)
        if misfit.max() >= _MAX_TIME_SCALE and not pinned:  # LSPB from rest: times far too short
            blends_misfit = candidate.blend_stretch is not None and bool(
                (candidate.blend_stretch > 1 + _LIMIT_TOLERANCE).any())
            raise TrajectoryError(
                f"times: no stretch of time up to {_MAX_TIME_SCALE:g}x fits the "
                + ("blends" if blends_misfit else "velocity limits"),
                reason="infeasible_blend" if blends_misfit else "velocity_limit", field="times",
                value=float(ratio.max()))
        if misfit.max() >= _MAX_TIME_SCALE:
            raise TrajectoryError(
                f"start_velocity: no stretch of time up to {_MAX_TIME_SCALE:g}x keeps the limits "
                f"from the start state (velocity {np.round(v_start, 6).tolist()} rad/s, "
                f"acceleration {np.round(a_start, 6).tolist()} rad/s^2); brake first",
                reason="start_state", field="start_velocity", value=float(ratio.max()))
        # fmax: a ratio that is NaN (a limit of 1e-300 against a moving start: inf / inf) steps
        # on geometrically too, up to _MAX_TIME_SCALE
        step = np.fmax(ratio, 1.25) if not synchronize else np.fmax(ratio.max(), 1.25)
        scale = np.where(ok, scale, np.minimum(scale * step, _MAX_TIME_SCALE))
    else:  # pragma: no cover - the stretch grows geometrically up to _MAX_TIME_SCALE
        raise TrajectoryError("could not fit the limits by stretching time", reason="internal")
    if misfit.any():  # >= 0
        # Peaks that do not shrink exactly as 1/k: bisect down to the smallest stretch that fits.
        while ((misfit > 0) & (scale - misfit > 1e-10 * scale)).any():
            mid = np.where(misfit > 0, 0.5 * (misfit + scale), scale)
            _, _, ok = fits(mid)
            scale, misfit = np.where(ok, mid, scale), np.where(ok, misfit, mid)
        candidate, _, _ = fits(scale)
    trajectory = Trajectory(method, candidate.make_polynomial(), candidate.knot_positions,
                            candidate.knot_times, float(scale.max()))
    if times is None and pinned:
        _raise_if_first_segment_turns(trajectory, q, method, v_max)
    return trajectory


# --- input ---------------------------------------------------------------------------------------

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
    if t[0] == 0.0 and steps.min() >= _MIN_STEP and math.isfinite(t[-1]):  # rising to a finite end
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
    if not (steps >= _MIN_STEP).all():
        i = int(np.argmax(steps < _MIN_STEP)) + 1
        raise TrajectoryError(f"times: knot {i}: {steps[i - 1]:.3g} s after knot {i - 1}, less "
                              f"than {_MIN_STEP:g} s", field="times", index=i, value=float(t[i]))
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


def _limit(value, j, field):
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


def _start_value(value, j, field):
    """(J,) start velocity or acceleration; None means 0."""
    if value is None:
        return np.zeros(j)
    v = np.asarray(value, dtype=float).reshape(-1) if np.ndim(value) else np.full(j, float(value))
    if v.shape != (j,):
        raise TrajectoryError(f"{field}: expected one value per joint ({j}), got shape {v.shape}",
                              field=field)
    _check_finite(v[None], field)
    return v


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
    if synchronize:
        # The same for every joint: the largest of each row, over a transposed copy, as numpy
        # reduces long contiguous rows much faster than (N-1, J)'s short ones (~2 us, not ~5).
        h = h.T.copy().max(axis=0)[:, None]
    if not h.min() > 0:  # a segment without a time (0, or NaN): does a joint move in it?
        unbounded = (d > 0) & ~(h > 0)
        if unbounded.any():
            i, k = (int(x) for x in np.argwhere(unbounded)[0])
            raise TrajectoryError(f"max_velocity: segment {i}, joint {k}: times=None needs a "
                                  f"finite limit to time a joint that moves",
                                  reason="missing_limit", field="max_velocity", index=i, joint=k)
    return np.maximum(h, MIN_SEGMENT_DURATION)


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
    peak_v, peak_a = _REST_TO_REST_PEAKS[method]  # d = 0 gives 0 (the limits are positive)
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
        found = lower <= upper * (1 + _LIMIT_TOLERANCE)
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


def _raise_if_first_segment_turns(trajectory, q, method, v_max):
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
        if lowest < -_LIMIT_TOLERANCE * v_max[k]:
            raise TrajectoryError(
                f"start_velocity: joint {k}: with the times the limits give the knots after it, "
                f"its velocity turns in the first segment ({lowest * sign[k]:.6g} rad/s against "
                f"its way to knot 1); brake first", reason="start_state", field="start_velocity",
                joint=k, value=float(lowest * sign[k]))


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
                  (u > v_max * (1 + _LIMIT_TOLERANCE)) |
                  (np.abs(w) > a_max * (1 + _LIMIT_TOLERANCE)),
                  u * u > 2.0 * a_max * d * (1 + _LIMIT_TOLERANCE))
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


# --- the methods: each builds a candidate for knot durations (N-1, J) and a time stretch (J,) ----

class _Candidate:
    """One build for given durations: the knots it passes and when, where its exact peaks are
    largest against a limit, for LSPB how its blends fit, and how to make its PiecewisePolynomial
    once it is chosen (polynomial methods: and how to stretch it, `stretched`)."""

    def __init__(self, knot_positions, knot_times, worst, limit_ratio, make_polynomial,
                 blend_stretch=None, raise_if_infeasible=None, stretched=None):
        self.knot_positions = knot_positions
        self.knot_times = knot_times
        self.worst = worst  # (0 velocity or 1 acceleration, limit (J,)) -> segment, joint, peak
        self.limit_ratio = limit_ratio  # (v_max, a_max, synchronize) -> (J,), all alike if sync.
        self.make_polynomial = make_polynomial
        self.blend_stretch = blend_stretch            # LSPB: (segments, J) > 1: misfit; or None
        self.raise_if_infeasible = raise_if_infeasible  # LSPB: names the misfit blend
        self.stretched = stretched                    # polynomials: (k (J,)) -> time stretched by k


class _Polynomial:
    """linear, cubic, spline and quintic: one polynomial per segment."""

    def __init__(self, method, q, v_knots, a_knots, via_velocities, v_start, a_start,
                 rest_to_rest_ties, shared_times):
        self.method, self.q, self.v_knots, self.a_knots = method, q, v_knots, a_knots
        self.via_velocities = via_velocities
        # None from rest; else they replace the first knot's values where they are not 0
        self.v_start, self.a_start = v_start, a_start
        # Times from the limits: the rest-to-rest segments that set them reach their limits
        # exactly, a tie that `_peak_ratio` would solve segment by segment.
        self.rest_to_rest_ties = rest_to_rest_ties
        # Synchronized: every joint passes each knot at the same time (one row of breaks).
        self.shared_times = shared_times

    def __call__(self, h, scale):
        q, method, known = self.q, self.method, None
        v = a = None
        if method == "linear":
            unit = np.stack([q[:-1], q[1:] - q[:-1]])
        else:
            v = self._knot_velocities(h, scale)
            if method == "quintic":  # a None: all 0
                if self.a_knots is not None or self.a_start is not None:
                    a = np.zeros(q.shape) if self.a_knots is None else \
                        self.a_knots / (scale * scale)
                    if self.a_start is not None:
                        a[0] = np.where(self.a_start != 0, self.a_start, a[0])
                if self.rest_to_rest_ties:
                    known = _rest_to_rest_peaks(q, v, a, h)
            unit = hermite_segments(5 if method == "quintic" else 3, q, v, h, a)
        return self._candidate(unit, h, _knot_times(h), v, a, known)

    def _candidate(self, unit, h, knot_times, v, a, known=None):
        """The candidate of segments in unit form (`hermite_segments`) lasting h, made from knot
        velocities v and accelerations a (N, J), or None."""
        def worst(which, limit):
            """The largest exact peak against limit (J,): its segment, joint and value, the first
            in (segment, joint) order on ties."""
            bounds = derivative_bounds(unit, h)[which]
            with np.errstate(invalid="ignore"):  # inf * 0 where a limit is infinite: NaN floor
                floor = limit * (bounds.lower / limit).max()
            peak, segment = largest_peaks(bounds, floor)
            return _first_largest(peak / limit, segment, peak)

        def stretched(k):
            """The same path in time stretched by k (J,), or by one number k for all joints:
            the unit form is the same in x = t/h (so velocities / k, accelerations / k^2), knot
            times k t."""
            return self._candidate(unit, h * k, knot_times * k, None if v is None else v / k,
                                   None if a is None else a / (k * k))

        def make_polynomial():
            coeffs = time_coefficients(unit, h, None if v is None else v[:-1],
                                       None if a is None else a[:-1])
            breaks = knot_times[:, 0] if self.shared_times else knot_times.T
            # The end state as planned: the last knot's velocity, and for quintic acceleration.
            end_acceleration = None if self.method != "quintic" else \
                np.zeros(self.q.shape[1]) if a is None else a[-1]
            return PiecewisePolynomial(breaks, coeffs, self.q[-1],
                                       None if v is None else v[-1], end_acceleration)

        return _Candidate(self.q, knot_times, worst,
                          lambda *limits: _peak_ratio(derivative_bounds(unit, h, lower=False),
                                                      *limits, known),
                          make_polynomial, stretched=stretched)

    def _knot_velocities(self, h, scale):
        q, given = self.q, self.v_knots
        v = np.zeros(q.shape) if given is None else given / scale
        if self.v_start is not None:
            v[0] = np.where(self.v_start != 0, self.v_start, v[0])
        if len(q) > 2:
            if self.method == "spline":
                v[1:-1] = spline_via_velocities(q, h, v[0], v[-1])
            elif given is None and self.via_velocities == "heuristic":
                v[1:-1] = heuristic_via_velocities(q, h)
        return v


class _LSPB:
    """Linear segments with parabolic blends, optionally through pseudo via points."""

    def __init__(self, q, blend, pass_through, via_velocities, v_start, from_limits):
        self.q, self.blend, self.v_start = q, blend, v_start
        self.pass_through, self.via_velocities = pass_through, via_velocities
        # Two knots from a moving start, timed from the limits: the trapezoid from v0
        # (`lspb.blends_from_state`), not the lecture's blends through a midpoint knot.
        self.from_state = from_limits and len(q) == 2 and bool(np.any(v_start != 0))

    def __call__(self, h, scale):
        q, must_contain, v0 = self.q, None, self.v_start
        if self.pass_through and len(q) > 2:
            t = np.concatenate([np.zeros((1, q.shape[1])), np.cumsum(h, axis=0)])
            via = heuristic_via_velocities(q, h) if self.via_velocities == "heuristic" else \
                np.zeros_like(q[1:-1])
            q, t, must_contain = lspb.pseudo_via_points(q, t, via)
            h = np.diff(t, axis=0)
        elif len(q) == 2 and np.any(v0 != 0) and not self.from_state:
            q, h = lspb.midpoint_knots(q, h)
        blend = self.blend
        if not np.isfinite(blend).all():  # neither blend_acceleration nor max_acceleration
            blend = np.where(np.isfinite(blend), blend, [
                DEFAULT_BLEND_FACTOR * lspb.minimum_acceleration(q, h, k, must_contain)
                for k in range(q.shape[1])])
        b = lspb.blends_from_state(q, h, blend, v0) if self.from_state else \
            lspb.blends(q, h, blend, v0)
        # No negative linear time (and no midpoint to contain): the blends' share of each
        # segment, t_d - t_lin, is within t_d, so they fit without computing how well.
        fit = must_contain is None and b.linear_times.min() >= 0  # False for NaN
        stretch = None if fit else lspb.stretch_needed(b, h, must_contain)

        def make_polynomial():
            return PiecewisePolynomial(*lspb.pieces(b, q[0], v0), q[-1], np.zeros(q.shape[1]))

        def worst(which, limit):
            """Peak |velocity| of each linear part or |acceleration| of each blend (knot)."""
            peak = np.abs(b.velocities) if which == 0 else \
                np.where(b.blend_times > 0, np.abs(b.accelerations), 0.0)
            excess = peak / limit
            segment = excess.argmax(axis=0)
            joints = np.arange(len(limit))
            return _first_largest(excess[segment, joints], segment, peak[segment, joints])

        return _Candidate(q, _knot_times(h), worst,
                          lambda v_max, a_max, synchronize: _alike(
                              np.abs(b.velocities).max(axis=0) / v_max, synchronize),
                          make_polynomial, stretch,
                          lambda: lspb.raise_if_infeasible(b, q, h, blend, must_contain))


def stop(position, velocity, max_acceleration):
    """Bring joints at `position` (J,) rad moving at `velocity` (J,) rad/s to rest at constant
    deceleration max_acceleration (J,) rad/s^2, each in |v|/a seconds, then hold: the brake used
    on cancel and before a plan that cannot start from a moving state. Velocity stays
    continuous and |velocity| only falls, so no limit can be exceeded."""
    q0 = np.asarray(position, dtype=float)
    v0 = np.asarray(velocity, dtype=float)
    a_max = _limit(max_acceleration, len(q0), "max_acceleration")
    duration = np.where(v0 != 0, np.abs(v0) / a_max, 0.0)
    deceleration = -np.sign(v0) * np.where(np.isfinite(a_max), a_max, 0.0)
    times = np.stack([np.zeros_like(duration), duration])  # one piece per joint
    coeffs = np.stack([q0, v0, 0.5 * deceleration], axis=-1)[None]
    q_rest = q0 + 0.5 * v0 * duration
    return Trajectory("stop", PiecewisePolynomial(times.T, coeffs, q_rest, np.zeros_like(q0)),
                      np.stack([q0, q_rest]), times, 1.0)


def _knot_times(durations):
    """(N, J) times from 0 of the knots that segments of durations (N-1, J) join."""
    times = np.empty((len(durations) + 1, durations.shape[1]))
    times[0] = 0.0
    np.add.accumulate(durations, axis=0, out=times[1:])  # cumsum, without its wrapper
    return times


# --- limits ------------------------------------------------------------------------------------

def _stretch_ratio(candidate, v_max, a_max, stretch_blends, synchronize):
    """Per joint: the stretch of time that would bring its peaks to the limits (<= 1: it fits);
    if synchronize, the largest of all for every joint.

    For the polynomial methods, peaks scale as 1/k (velocity) and 1/k^2 (acceleration); LSPB keeps
    its blend acceleration (checked against the limit up front), so only velocity and the fit of
    its blends count there. Blends that do not fit raise unless `stretch_blends` (the times come
    from the limits, or the blends run at max_acceleration and on_limit is "scale").
    """
    blend_stretch = candidate.blend_stretch
    if blend_stretch is not None and (blend_stretch > 1 + _LIMIT_TOLERANCE).any():
        if not stretch_blends:
            candidate.raise_if_infeasible()
        ratio = np.where(np.isfinite(blend_stretch), blend_stretch, 2.0).max(axis=0)
        if not synchronize:  # a joint whose blends fit is judged by its velocity as well
            fit = ratio <= 1 + _LIMIT_TOLERANCE
            with np.errstate(invalid="ignore"):  # the others' slopes may be NaN
                ratio[fit] = np.maximum(ratio, candidate.limit_ratio(v_max, a_max, False))[fit]
        return _alike(ratio, synchronize)
    if v_max.min() == np.inf and a_max.min() == np.inf:  # unlimited
        return np.zeros(len(v_max))
    return candidate.limit_ratio(v_max, a_max, synchronize)


def _alike(ratio, synchronize):
    """Ratios per joint (J,), or if synchronize their largest for every joint."""
    return np.full(len(ratio), ratio.max()) if synchronize else ratio


def _rest_to_rest_peaks(q, v, a, h):
    """The quintic segments (N-1, J) that go from rest to rest (v = a = 0 at both knots; a None:
    all 0), and their exact peaks there: |v| = 15/8 |dq|/h and |a| = 10/sqrt(3) |dq|/h^2."""
    still = v == 0 if a is None else (v == 0) & (a == 0)
    d = np.abs(q[1:] - q[:-1])
    peak_v, peak_a = _REST_TO_REST_PEAKS["quintic"]
    return still[:-1] & still[1:], peak_v * d / h, peak_a * d / (h * h)


def _peak_ratio(bounds, v_max, a_max, synchronize, known=None):
    """max(|v| / v_max, sqrt(|a| / a_max)) over the segments (N-1, J) of each joint, or of all
    joints if synchronize, (J,): exact where it exceeds 1 + _LIMIT_TOLERANCE; where it does not,
    an upper bound that does not either (the limits hold, by how much does not matter).

    bounds: the PeakBounds of velocity and of acceleration (`derivative_bounds`). Squared, the
    ratio is max((|v| / v_max)^2, |a| / a_max). Where its upper bound exceeds 1 +
    _LIMIT_TOLERANCE, the segment with the largest upper bound is solved exactly
    (`PeakBounds.solve`), then those whose upper bound reaches the ratio it gives.
    known: segments (N-1, J) whose exact peaks are known, and their peaks of |v| and |a|
    (`_rest_to_rest_peaks`), or None.
    """
    velocity, acceleration = bounds
    if known is not None:  # bounds that are the peak
        where, *peaks = known
        for quantity_bounds, peak in zip(bounds, peaks):
            np.copyto(quantity_bounds.upper, peak, where=where)
    inverse_v, inverse_a = 1.0 / v_max, 1.0 / a_max  # 0 where unlimited
    upper = velocity.upper * inverse_v  # (N-1, J) squared ratios' upper bounds, in place
    np.multiply(upper, upper, out=upper)
    np.maximum(upper, acceleration.upper * inverse_a, out=upper)
    # The segment with the largest upper bound (of all, or of each joint), flat index segment *
    # J + joint, and that bound (the ratio where it holds).
    joints = upper.shape[1]
    tops = upper.argmax(axis=None if synchronize else 0)
    tops = [int(tops)] if synchronize else (tops * joints + np.arange(joints)).tolist()
    bound = [upper.item(i) for i in tops]
    over = [b > (1 + _LIMIT_TOLERANCE) ** 2 for b in bound]
    exact = velocity.upper is velocity.lower and acceleration.upper is acceleration.lower
    if exact or not any(over):
        return np.full(joints, math.sqrt(bound[0])) if synchronize else np.sqrt(bound)
    # Solved, the top segment gives a ratio that the maximum reaches; only segments whose upper
    # bound reaches it too, less a relative 2e-12 for rounding, can hold the maximum, and those
    # are solved as well, the largest bound first.
    limits = [inverse_v.tolist(), inverse_a.tolist()]
    best = [_raise_best(0.0, bounds, limits, i) if o else b for i, o, b in zip(tops, over, bound)]
    reach = [b * (1 - 2e-12) if o else np.inf for o, b in zip(over, best)]
    index = (upper >= (reach[0] if synchronize else np.array(reach))).ravel().nonzero()[0]
    if len(index) > sum(over):  # more than the tops solved
        others = [i for i in index.tolist() if i not in tops]
        for i in sorted(others, key=upper.ravel().__getitem__, reverse=True):
            best[i % len(best)] = _raise_best(best[i % len(best)], bounds, limits, i)
    return np.full(joints, math.sqrt(best[0])) if synchronize else np.sqrt(best)


def _raise_best(best, bounds, inverse_limits, i):
    """The larger of best and the exact squared ratio (`_peak_ratio`) of segment i (an index
    into the flat (N-1, J)): of velocity and of acceleration, the one with the larger upper bound
    first, and the other only if its upper bound can still reach best."""
    joint = i % len(inverse_limits[0])
    (velocity, acceleration), (inverse_v, inverse_a) = bounds, inverse_limits
    ratios = [((velocity.upper.flat[i] * inverse_v[joint]) ** 2, velocity, inverse_v[joint], 2),
              (acceleration.upper.flat[i] * inverse_a[joint], acceleration, inverse_a[joint], 1)]
    if ratios[1][0] > ratios[0][0]:
        ratios.reverse()
    for upper, quantity, inverse, power in ratios:
        if upper < best * (1 - 2e-12):
            break
        exact = quantity.upper is quantity.lower
        peak = quantity.upper.flat[i] if exact else quantity.solve(i)
        best = max(best, _power(peak * inverse, power))
    return best


def _power(x, power):
    """x ** power, inf where it overflows (a Python float raises OverflowError instead: a peak
    of 1e200 times the limit is a ratio beyond any stretch of time)."""
    try:
        return x ** power
    except OverflowError:
        return math.inf


def _first_largest(excess, segment, peak):
    """Of each joint's largest excess (J,) over a limit, in its first segment (J,), the largest,
    the first in (segment, joint) order on ties: segment, joint, peak."""
    joints = np.flatnonzero(excess == excess.max())
    k = int(joints[np.argmin(segment[joints])])
    return int(segment[k]), k, float(peak[k])


def _raise_limit(candidate, v_max, a_max):
    """on_limit='reject': name the worst segment and joint, its peak and the limit."""
    for which, quantity, limit in ((0, "velocity", v_max), (1, "acceleration", a_max)):
        i, k, peak = candidate.worst(which, limit)
        if peak / limit[k] > 1 + _LIMIT_TOLERANCE:
            unit = "rad/s" if quantity == "velocity" else "rad/s^2"
            where = f"segment {i} (knots {i}->{i + 1})" if quantity == "velocity" or \
                candidate.stretched else f"knot {i}"  # LSPB accelerates in its knots' blends
            raise TrajectoryError(
                f"max_{quantity}: {where}, joint {k}: peak |{quantity}| {peak:.6g} {unit} "
                f"exceeds the limit {limit[k]:.6g} {unit} (on_limit='reject')",
                reason=f"{quantity}_limit", field=f"max_{quantity}", index=i, joint=k,
                value=peak, limit=float(limit[k]))
