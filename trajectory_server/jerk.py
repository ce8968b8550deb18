"""Jerk-limited, time-optimal motion: ruckig (community edition) plans each segment, from the
state it starts in to the next knot's state, under |velocity|, |acceleration| and |jerk| limits.

Radians and seconds: positions rad, velocities rad/s, accelerations rad/s^2, jerk rad/s^3.

Ruckig's profiles are piecewise cubic in time: a pre-trajectory brake of up to 2 phases (only when
the start state would pass a limit), then 7 phases of constant jerk, each starting from a state
(p, v, a) that ruckig reports. Each phase is the cubic p + v t + a/2 t^2 + jerk/6 t^3 (ruckig's own
`integrate`), so the plan becomes a PiecewisePolynomial of cubic pieces that samples, bounds and
reports peaks like every other method (`JerkLimitedTrajectory`). The community edition plans one
segment at a time (its offline waypoint support is the pro edition's): several knots are one
calculation per segment, each from where the previous one ended as planned.
"""

import math
from functools import cached_property

import numpy as np
import ruckig

from .errors import TrajectoryError
from .limits import LIMIT_TOLERANCE
from .plan_candidates import knot_times
from .plan_durations import MIN_SEGMENT_DURATION
from .plan_input import limit, start_value
from .polynomial import PiecewisePolynomial, heuristic_via_velocities
from .trajectory import Trajectory

MAX_SEGMENT_DURATION = 7.6e3
"""Seconds: ruckig refuses a longer trajectory (its Result::ErrorTrajectoryDuration)."""
_PIECES = 9  # per segment and joint: the brake's 2 phases, then ruckig's 7
_FOUND = ruckig.Result.Working, ruckig.Result.Finished  # calculate's success
_PLANNERS = {}  # joints -> ruckig.Ruckig. Calls hold the GIL (the binding releases none), so one
# instance serves every thread; its construction costs as much as a calculation.


def rest_to_rest_duration(distance, v_max, a_max, j_max):
    """The time-optimal rest-to-rest duration (s) for |distance| rad under the limits (arrays
    that broadcast). The profile is symmetric; reaching a velocity v from rest takes
    t(v) = a/j + v/a where v > a^2/j (a constant-acceleration phase), else 2 sqrt(v/j), and
    accelerating to v and back to rest covers v t(v). So: d >= v_max t(v_max) cruises, T =
    d / v_max + t(v_max); else d > 2 a^3/j^2 peaks at v_p = 2 d / (sqrt(a^2/j^2 + 4 d/a) + a/j)
    (the root of d = v_p (v_p/a + a/j)), T = 2 (a/j + v_p/a); else T = 2 (4 d / j)^(1/3)."""
    d = np.abs(distance)
    a_over_j = a_max / j_max
    reach = np.where(v_max > a_max * a_over_j, a_over_j + v_max / a_max,
                     2.0 * np.sqrt(v_max / j_max))
    peak = 2.0 * d / (np.sqrt(a_over_j * a_over_j + 4.0 * d / a_max) + a_over_j)
    return np.where(d >= v_max * reach, d / v_max + reach,
                    np.where(d > 2.0 * a_max * a_over_j * a_over_j, 2.0 * (a_over_j + peak / a_max),
                             2.0 * np.cbrt(4.0 * d / j_max)))


def plan(q, durations, v_max, a_max, j_max, v_knots, a_knots, via_velocities, v_start, a_start,
         on_limit, synchronize):
    """`interpolation.plan(..., method="jerk_limited")` after its input checks: knots q (N, J),
    segment durations (N-1,) s or None (time-optimal), limits (J,), knot velocities and
    accelerations (N, J) or None, start velocity and acceleration (J,) or None where none is
    given (or all 0). See that docstring."""
    n, joints = q.shape
    given = v_knots is not None or a_knots is not None  # states a brake may have to start
    pinned = v_start is not None or a_start is not None
    if given or pinned or (n > 2 and via_velocities == "heuristic"):
        v, a = _knot_states(q, durations, v_max, a_max, j_max, v_knots, a_knots, via_velocities,
                            v_start, a_start, synchronize)
        velocities, accelerations = v.tolist(), a.tolist()
    else:  # at rest at every knot: rows of 0 without arrays of them (~0.9 us of np.zeros, tolist)
        velocities = accelerations = [[0.0] * joints] * n
    planner = _Planner(joints, v_max, a_max, j_max,
                       synchronize or durations is not None, on_limit, synchronize)
    if given or pinned:
        _check_states(v, a, v_max, a_max, j_max)  # the heuristic's are within the limits
    if durations is not None:  # (from the limits: when ruckig fails, `_calculate`)
        _check_length(q[1:] - q[:-1], durations, v_max)
    positions = q.tolist()
    state = [positions[0], velocities[0], accelerations[0]]
    segments, stretch = [], 1.0
    for i in range(n - 1):
        minimum = None if durations is None else float(durations[i])
        target = [positions[i + 1], velocities[i + 1], accelerations[i + 1]]
        segment = planner.segment(i, state, target, minimum,
                                  braked=given or (i == 0 and pinned), last=i == n - 2)
        if minimum is not None:
            stretch = max(stretch, max(segment.durations) / minimum)
        segments.append(segment)
        # The next starts where this one ended as planned: its position, and the knot's
        # velocity and acceleration, which ruckig meets to ~1e-13.
        state = [segment.end_positions, target[1], target[2]]
    return JerkLimitedTrajectory("jerk_limited", segments, q, _knot_times(segments), stretch,
                                 (velocities[-1], accelerations[-1]))


def _knot_states(q, durations, v_max, a_max, j_max, v_knots, a_knots, via_velocities, v_start,
                 a_start, synchronize):
    """The knot velocities and accelerations (N, J) of `plan`: the given ones or 0, the start
    state in row 0 where it is not 0, and the heuristic via velocities unless given or "zero"."""
    v = np.zeros(q.shape) if v_knots is None else v_knots.copy()
    a = np.zeros(q.shape) if a_knots is None else a_knots.copy()
    if v_start is not None:
        v[0] = np.where(v_start != 0, v_start, v[0])
    if a_start is not None:
        a[0] = np.where(a_start != 0, a_start, a[0])
    if len(q) > 2 and v_knots is None and via_velocities == "heuristic":
        v[1:-1] = np.clip(heuristic_via_velocities(q, _heuristic_durations(
            q[1:] - q[:-1], durations, v_max, a_max, j_max, synchronize)),
            -v_max, v_max)  # clip: rounding
    return v, a


def _knot_times(segments):
    """(N, J) s: when each joint passes each knot, the sums of the segments' durations."""
    if len(segments) == 1:  # its durations are the sums: ~1.4 us of a list of rows and a sum
        return np.array([[0.0] * len(segments[0].durations), segments[0].durations])
    return knot_times(np.array([segment.durations for segment in segments]))


def _check_finite_limits(v_max, a_max, j_max):
    """Each limit finite (positive they are already), or TrajectoryError "missing_limit"."""
    for field, values in (("max_velocity", v_max), ("max_acceleration", a_max),
                          ("max_jerk", j_max)):
        if not values.max() < np.inf:  # NaN was refused already
            k = int(np.argmax(~(values < np.inf)))
            raise TrajectoryError(f"{field}: joint {k}: jerk_limited needs finite max_velocity "
                                  f"(rad/s), max_acceleration (rad/s^2) and max_jerk (rad/s^3)",
                                  reason="missing_limit", field=field, joint=k)


def brake(position, velocity, acceleration, max_acceleration, max_jerk):
    """Bring joints at position (J,) rad, velocity (J,) rad/s and acceleration (J,) rad/s^2 to
    rest (velocity and acceleration 0) time-optimally under max_acceleration (J,) rad/s^2 and
    max_jerk (J,) rad/s^3, each joint in its own time (ruckig's velocity interface), then hold:
    the jerk-limited cancel brake. Acceleration stays continuous. From a state whose velocity
    must grow before it can fall (v a > 0), |v| first rises by a^2 / (2 max_jerk): no jerk
    within the limit avoids that. A JerkLimitedTrajectory with method "stop"."""
    q0 = start_value(position, np.size(position), "position")
    joints = len(q0)
    v0 = start_value(velocity, joints, "velocity")
    a0 = start_value(acceleration, joints, "acceleration")
    a_max = limit(max_acceleration, joints, "max_acceleration")
    j_max = limit(max_jerk, joints, "max_jerk")
    planner = _Planner(joints, np.ones(joints), a_max, j_max, False, "scale", False)  # v: unused
    planner.input.control_interface = ruckig.ControlInterface.Velocity
    segment = planner.segment(0, [q0.tolist(), v0.tolist(), a0.tolist()],
                              [q0.tolist(), [0.0] * joints, [0.0] * joints], None,
                              braked=True, last=False)
    trajectory = JerkLimitedTrajectory("stop", [segment], np.array([q0, segment.end_positions]),
                                       _knot_times([segment]), 1.0, ([0.0] * joints,) * 2)
    trajectory.prepare()  # a brake is streamed at once: not in the stream's first tick
    return trajectory


class JerkLimitedTrajectory(Trajectory):
    """An interpolation.Trajectory (the same interface and conventions) made of ruckig
    segments. Its PiecewisePolynomial of cubic pieces is made from the segments' profiles on
    first use: each joint's 9 per segment (empty phases last 0 s), and when the joints share
    their knot times, every joint's re-expressed at all joints' phase boundaries, so that all
    share one row of breaks (which samples several times faster). The hold after a joint's last
    knot is at the knot's position exactly."""

    def __init__(self, method, segments, knot_positions, knot_times, time_scale, end_state):
        # Not Trajectory.__init__: that stores a PiecewisePolynomial made up front.
        self.method = method
        self._segments = segments
        self._end_state = end_state  # the last knot's velocities and accelerations, lists of J
        self.knot_positions = knot_positions
        self.knot_times = knot_times
        self.time_scale = time_scale
        self.duration = max(knot_times[-1].tolist())  # (a numpy reduction costs more here)

    def prepare(self):
        """Make the PiecewisePolynomial now (~0.1-0.3 ms for a segment) rather than in the first
        call that needs it (sample, peaks, position_bounds, polynomials). Returns self."""
        _ = self._polynomial  # a cached_property: made here, once
        return self

    @cached_property
    def _polynomial(self):
        # (5, segments, joints, pieces): durations, then the start p, v, a and the jerk of each
        pieces = np.array([s.pieces for s in self._segments]).transpose(2, 0, 1, 3)
        durations, p, v, a, jerk = pieces
        segments, joints = durations.shape[:2]
        coefficients = np.stack([p, v, 0.5 * a, jerk / 6.0], axis=-1)  # (S, J, pieces, 4)
        coefficients = coefficients.transpose(0, 2, 1, 3).reshape(-1, joints, 4)
        # Each joint's breaks from its knot times, every segment's last one at the next knot
        # (a synchronized profile's phases sum to the segment's duration up to rounding).
        ends = np.cumsum(durations, axis=2) + self.knot_times[:-1, :, None]
        ends[:, :, -1] = self.knot_times[1:]
        np.minimum(ends, self.knot_times[1:, :, None], out=ends)
        breaks = np.zeros((joints, segments * _PIECES + 1))
        breaks[:, 1:] = ends.transpose(1, 0, 2).reshape(joints, -1)
        if (self.knot_times == self.knot_times[:, :1]).all():
            breaks, coefficients = _shared_breaks(breaks, coefficients)
        return PiecewisePolynomial(breaks, coefficients, self.knot_positions[-1],
                                   *self._end_state)


def _shared_breaks(breaks, coefficients):
    """Cubic pieces of each joint on its own breaks (J, M+1), coefficients (M, J, 4), as pieces
    on the union of all breaks (K+1,): at a union break u inside a joint's piece starting at b,
    the same cubic in t - u (its p, v, a/2 at dt = u - b, the same jerk/6); a joint's piece that
    starts at u keeps its coefficients exactly. Returns the union and coefficients (K, J, 4)."""
    union = np.unique(breaks)  # sorted; the empty pieces' repeated breaks once
    starts = union[:-1]
    joints, m = len(breaks), len(coefficients)
    # Each joint's piece holding each start, in one search: k + i t sorts by joint, then time.
    rows = np.arange(joints)[:, None]
    keys = (rows + 1j * breaks).ravel()
    piece = np.searchsorted(keys, (rows + 1j * starts).ravel(), side="right").reshape(joints, -1)
    piece = np.minimum(piece - rows * breaks.shape[1] - 1, m - 1).T  # (K, J)
    dt = starts[:, None] - breaks[rows.T, piece]
    c0, c1, c2, c3 = coefficients[piece, rows.T].transpose(2, 0, 1)
    shared = np.empty((len(starts), joints, 4))
    shared[..., 0] = c0 + dt * (c1 + dt * (c2 + dt * c3))
    shared[..., 1] = c1 + dt * (2.0 * c2 + 3.0 * dt * c3)
    shared[..., 2] = c2 + 3.0 * dt * c3
    shared[..., 3] = c3
    return union, shared


class _Segment:
    """One ruckig calculation: each joint's duration (s) and position at its end as planned
    (lists; None for the last segment), and its profiles (a ruckig.Trajectory or a list of
    profiles), read into pieces on first use. braked: its start state may need ruckig's brake
    (a state from the input, not one that a previous segment ended in)."""

    def __init__(self, durations, end_positions, profiles, braked=False, pieces=None):
        self.durations = durations
        self.end_positions = end_positions
        self._profiles, self._braked, self._pieces = profiles, braked, pieces

    @classmethod
    def still(cls, positions, duration):
        """A segment that holds `positions` (a list) at rest for duration s."""
        empty = [0.0] * _PIECES
        return cls([duration] * len(positions), positions, None,
                   pieces=[[empty, [p] * _PIECES, empty, empty, empty] for p in positions])

    @property
    def pieces(self):
        """Per joint: the durations, start positions, velocities, accelerations and jerks of
        its 9 pieces (lists), the brake's 2 first (empty where it has none)."""
        if self._pieces is None:
            profiles = self._profiles
            if isinstance(profiles, ruckig.Trajectory):
                profiles = profiles.profiles[0]
            self._pieces = [_pieces(profile, duration, self._braked)
                            for profile, duration in zip(profiles, self.durations)]
        return self._pieces


def _pieces(profile, duration, braked):
    """One joint's pieces (see `_Segment.pieces`) from its ruckig profile lasting duration s:
    the brake's phases first where it was braked and the 7 phases do not fill the duration."""
    t, p, v, a, jerk = profile.t, profile.p, profile.v, profile.a, profile.j
    if braked and duration > sum(t):  # > by rounding alone: the brake is empty
        brake = profile.brake
        if brake.duration > 0:
            return [brake.t + t, brake.p + p[:7], brake.v + v[:7], brake.a + a[:7],
                    brake.j + jerk]
    return [[0.0, 0.0] + t, p[:1] * 2 + p[:7], v[:1] * 2 + v[:7], a[:1] * 2 + a[:7],
            [0.0, 0.0] + jerk]


class _Planner:
    """Ruckig's input for one plan, and its calculation of one segment."""

    def __init__(self, joints, v_max, a_max, j_max, time_synchronized, on_limit, synchronize):
        limits = v_max.tolist(), a_max.tolist(), j_max.tolist()
        if math.inf in limits[0] + limits[1] + limits[2]:  # on the lists ruckig takes anyway
            _check_finite_limits(v_max, a_max, j_max)
        if joints not in _PLANNERS:
            _PLANNERS[joints] = ruckig.Ruckig(joints)
        self.ruckig = _PLANNERS[joints]
        self.input = ruckig.InputParameter(joints)
        self.input.max_velocity, self.input.max_acceleration, self.input.max_jerk = limits
        self.input.synchronization = ruckig.Synchronization.Time if time_synchronized else \
            ruckig.Synchronization.No
        self.time_synchronized = time_synchronized
        self.limits = v_max, a_max
        self.on_limit, self.synchronize = on_limit, synchronize

    def segment(self, i, start, target, minimum, braked, last):
        """Segment i from start to target ([positions, velocities, accelerations], lists),
        lasting at least `minimum` s (None: time-optimal): a _Segment (its end positions unless
        it is the last)."""
        inp = self.input
        inp.current_position, inp.current_velocity, inp.current_acceleration = start
        inp.target_position, inp.target_velocity, inp.target_acceleration = target
        inp.minimum_duration = minimum
        trajectory = self._calculate(i)
        duration = trajectory.duration
        if minimum is None and duration == 0.0:  # nothing moves: MIN_SEGMENT_DURATION at rest
            return _Segment.still(start[0], MIN_SEGMENT_DURATION)
        if not self.time_synchronized:
            return _unsynchronized(trajectory.profiles[0], trajectory.independent_min_durations,
                                   braked, last)
        if minimum is not None and duration > minimum * (1 + LIMIT_TOLERANCE):
            if self.on_limit == "reject":
                self._raise_too_short(i, trajectory, minimum)
            if not self.synchronize:
                return self._each_its_own(i, trajectory, minimum, braked, last)
        return _Segment([duration] * len(start[0]),
                        None if last else trajectory.at_time(duration)[0], trajectory, braked)

    def _each_its_own(self, i, trajectory, minimum, braked, last):
        """synchronize=False, times given: the joints that can last `minimum` do, the others
        take their own shortest time (a Time-synchronized calculation of the first, and of
        all, unsynchronized, for the others)."""
        inp = self.input
        slow = [d > minimum * (1 + LIMIT_TOLERANCE)
                for d in trajectory.independent_min_durations]
        inp.minimum_duration = None
        inp.synchronization = ruckig.Synchronization.No
        own = self._calculate(i)
        profiles, durations = own.profiles[0], list(own.independent_min_durations)
        inp.synchronization = ruckig.Synchronization.Time
        if not all(slow):
            inp.minimum_duration = minimum
            inp.enabled = [not s for s in slow]
            timed = self._calculate(i)
            inp.enabled = [True] * len(slow)
            for k, s in enumerate(slow):
                if not s:
                    profiles[k], durations[k] = timed.profiles[0][k], timed.duration
        return _unsynchronized(profiles, durations, braked, last)

    def _calculate(self, i):
        """Ruckig's calculation of segment i (knots i -> i+1); its failures as TrajectoryError:
        "too_long" past MAX_SEGMENT_DURATION (which ruckig refuses with more than one joint),
        else "no_profile"."""
        inp = self.input
        trajectory = ruckig.Trajectory(inp.degrees_of_freedom)
        try:
            result = self.ruckig.calculate(inp, trajectory)
        except ruckig.RuckigError as error:
            result = str(error).strip().split(" input:")[0].removeprefix("[ruckig] ")
        except ValueError:  # a Result the binding does not list: -101, ErrorTrajectoryDuration
            result = f"over its {MAX_SEGMENT_DURATION:g} s"
        duration = trajectory.duration  # set before ruckig refuses a long one
        if result in _FOUND and \
                0.0 <= duration <= MAX_SEGMENT_DURATION:
            return trajectory
        _check_length(np.subtract(inp.target_position, inp.current_position)[None],
                      [duration] if duration > MAX_SEGMENT_DURATION else None,
                      self.limits[0], offset=i)
        raise TrajectoryError(f"jerk_limited: segment {i} (knots {i}->{i + 1}): ruckig found no "
                              f"profile ({result}, duration {duration} s)", reason="no_profile",
                              index=i)

    def _raise_too_short(self, i, trajectory, minimum):
        """on_limit='reject': the given duration of segment i cannot be met. The joint that needs
        the longest, and the limit its time-optimal profile reaches (velocity, else
        acceleration, else jerk: the bang-bang profile always runs at max_jerk)."""
        shortest = trajectory.independent_min_durations
        k = int(np.argmax(shortest))
        profile = trajectory.profiles[0][k]
        (v_max, a_max), near = self.limits, 1 - 1e-9
        if max(map(abs, profile.v)) >= v_max[k] * near:
            quantity, limit, unit = "velocity", v_max[k], "rad/s"
        elif max(map(abs, profile.a)) >= a_max[k] * near:
            quantity, limit, unit = "acceleration", a_max[k], "rad/s^2"
        else:
            quantity, limit, unit = "jerk", self.input.max_jerk[k], "rad/s^3"
        raise TrajectoryError(
            f"times: segment {i} (knots {i}->{i + 1}), joint {k}: {minimum:.6g} s cannot be met: "
            f"the limits allow {trajectory.duration:.6g} s at the least (joint {k} alone "
            f"{shortest[k]:.6g} s, at max_{quantity} {limit:.6g} {unit}; on_limit='reject')",
            reason=f"{quantity}_limit", field="times", index=i + 1, joint=k, value=minimum,
            limit=trajectory.duration)


def _unsynchronized(profiles, durations, braked, last):
    """A _Segment of joints that each end at their own time: their end positions from their
    profiles (ruckig's state after the last phase)."""
    return _Segment(durations, None if last else [profile.p[7] for profile in profiles],
                    profiles, braked)


def _heuristic_durations(dq, durations, v_max, a_max, j_max, synchronize):
    """Segment durations (N-1, J or 1) for the heuristic via velocities: the given ones, at least
    max |dq| / v_max (shorter cannot be met: then the slopes, and so the via velocities, stay
    within v_max), or the rest-to-rest time-optimal ones; the slowest joint's if synchronize."""
    if durations is None:
        h = rest_to_rest_duration(dq, v_max, a_max, j_max)
    else:
        h = np.maximum(durations[:, None], np.abs(dq) / v_max)
    h = h.max(axis=1, keepdims=True) if synchronize else h
    return np.maximum(h, MIN_SEGMENT_DURATION)  # a still segment: slopes 0, not 0/0


def _check_states(v, a, v_max, a_max, j_max):
    """Every knot state within the limits, and one the limits can hold: leaving a knot with
    acceleration a, the velocity reaches v + a|a| / (2 j_max) before a can return to 0 (and came
    from v - a|a| / (2 j_max) arriving). The start (knot 0): TrajectoryError "start_state";
    others "velocity_limit" or "acceleration_limit"."""
    tolerance = 1 + LIMIT_TOLERANCE
    drift = a * np.abs(a) / (2.0 * j_max)
    reach = np.maximum(np.abs(v + drift), np.abs(v - drift))
    reach[0] = np.abs(v[0] + drift[0])   # the start only leaves,
    reach[-1] = np.abs(v[-1] - drift[-1])  # the end only arrives
    over_v, over_a = reach > v_max * tolerance, np.abs(a) > a_max * tolerance
    if not (over_v.any() or over_a.any()):
        return
    i, k = (int(x) for x in np.argwhere(over_v | over_a)[0])
    passes = f"passes max_velocity {v_max[k]:.6g} rad/s: it reaches {reach[i, k]:.6g} rad/s " \
        f"(v +- a|a| / (2 max_jerk), max_jerk {j_max[k]:.6g} rad/s^3)"
    if i == 0:
        what = f"|acceleration| {abs(a[0, k]):.6g} rad/s^2 exceeds max_acceleration " \
            f"{a_max[k]:.6g} rad/s^2" if over_a[0, k] else passes
        raise TrajectoryError(
            f"start_velocity: joint {k}: the start state (velocity {v[0, k]:.6g} rad/s, "
            f"acceleration {a[0, k]:.6g} rad/s^2) {what}; brake first", reason="start_state",
            field="start_velocity", joint=k, value=float(v[0, k]))
    if over_a[i, k]:
        raise TrajectoryError(
            f"accelerations: knot {i}, joint {k}: |acceleration| {abs(a[i, k]):.6g} rad/s^2 "
            f"exceeds max_acceleration {a_max[k]:.6g} rad/s^2", reason="acceleration_limit",
            field="accelerations", index=i, joint=k, value=float(a[i, k]), limit=float(a_max[k]))
    raise TrajectoryError(f"velocities: knot {i}, joint {k}: the knot state {passes}",
                          reason="velocity_limit", field="velocities", index=i, joint=k,
                          value=float(reach[i, k]), limit=float(v_max[k]))


def _check_length(dq, durations, v_max, offset=0):
    """No segment longer than ruckig plans (TrajectoryError "too_long"): max |dq| / v_max, or
    its given duration, is a lower bound on its duration. dq (M, J) of segments offset.."""
    lower = (np.abs(dq) / v_max).max(axis=1)
    if durations is not None:
        lower = np.maximum(lower, durations)
    if lower.max() > MAX_SEGMENT_DURATION:
        k = int(np.argmax(lower > MAX_SEGMENT_DURATION))
        i = k + offset
        raise TrajectoryError(f"positions: segment {i} (knots {i}->{i + 1}) needs at least "
                              f"{lower[k]:.6g} s, over ruckig's {MAX_SEGMENT_DURATION:g} s per "
                              f"segment", reason="too_long", field="positions", index=i,
                              value=float(lower[k]), limit=MAX_SEGMENT_DURATION)
