"""plan(): waypoints and durations -> a smooth joint trajectory that respects velocity and
acceleration limits. The one entry to interpolation; numpy and scipy only.

Units: radians and seconds (the core itself would work in any consistent units).

plan() runs in steps, as ruckig's calculator does: check the input (`plan_input.check_input`),
each segment's duration, given or the minimum from the limits (`plan_durations`, ruckig's step
1), then fit the durations to the limits (`plan_fit.LimitFit`, its step 2) with the candidates
of each family (`plan_candidates`). jerk_limited goes to `jerk` after the check.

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
  first knot keeps the limits and neither reverses nor passes the knot (`plan_durations`:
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

import numpy as np

from . import jerk
from .errors import TrajectoryError
from .plan_durations import (MIN_SEGMENT_DURATION, raise_if_first_segment_turns,
                             segment_durations)
from .plan_fit import LimitFit
from .plan_input import CORE_RANGE, METHODS, check_input, check_magnitudes, limit, start_value
from .polynomial import PiecewisePolynomial
from .trajectory import Trajectory

__all__ = ["plan", "stop", "Trajectory", "TrajectoryError", "METHODS", "MIN_SEGMENT_DURATION",
           "CORE_RANGE"]

_MAX_BRAKE = 1e306
"""s and rad: the longest brake `stop` makes (sampled by Horner's rule, `polynomial.LONG`)."""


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
    (J,) or scalar, default max_acceleration, else 1.5 times the smallest that fits
    (plan_candidates.DEFAULT_BLEND_FACTOR). pass_through: LSPB pseudo via points so that every
    waypoint is reached exactly at its own time. max_velocity, max_acceleration: (J,) or scalar
    limits, None or inf for unlimited. on_limit: "scale" or "reject" (given times only).
    synchronize: all joints start and stop together. See the module docstring for the timing.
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
    Accepted magnitudes (CORE_RANGE, `plan_input.check_magnitudes`): positions, knot and start
    velocities and accelerations up to 1e12, times up to 1e12 s (steps of at least 1e-12 s), and
    max_velocity, max_acceleration and blend_acceleration within 1e-12..1e12 or inf; beyond,
    "invalid_input" ("too_long" for times, "start_state" for the start state), and a start
    state above its limit is "start_state" at once. jerk_limited: ruckig's own bounds (`jerk`).
    """
    p = check_input(positions, times, method, velocities, accelerations, via_velocities,
                    blend_acceleration, pass_through, max_velocity, max_acceleration, on_limit,
                    synchronize, start_velocity, start_acceleration, max_jerk)
    if p.method == "jerk_limited":
        return jerk.plan(p.q, p.steps, p.v_max, p.a_max, p.j_max, p.v_knots, p.a_knots,
                         p.via_velocities, p.v_start if p.moving else None,
                         p.a_start if p.accelerating else None, p.on_limit, p.synchronize)
    durations = segment_durations(p)                  # step 1: given, or the minimum
    candidate, scale = LimitFit(p, durations).solve()  # step 2: fit to the limits
    trajectory = Trajectory(method, candidate.polynomial(), candidate.knot_positions,
                            candidate.knot_times, float(scale.max()))
    if p.steps is None and p.pinned:
        raise_if_first_segment_turns(trajectory, p.q, method, p.v_max)
    return trajectory


def stop(position, velocity, max_acceleration):
    """Bring joints at `position` (J,) rad moving at `velocity` (J,) rad/s to rest at constant
    deceleration max_acceleration (J,) rad/s^2, each in |v|/a seconds, then hold: the brake used
    on cancel and before a plan that cannot start from a moving state. Velocity stays
    continuous and |velocity| only falls, so no limit can be exceeded.

    Position and velocity finite and within CORE_RANGE; any positive max_acceleration (a brake
    is never refused for its limit), but a brake longer than _MAX_BRAKE s or rad is "too_long":
    beyond, its samples would overflow."""
    q0 = start_value(position, np.size(position), "position")
    v0 = start_value(velocity, len(q0), "velocity")
    a_max = limit(max_acceleration, len(q0), "max_acceleration")
    check_magnitudes(dict(position=q0, velocity=v0), {}, {})
    with np.errstate(over="ignore"):  # beyond _MAX_BRAKE: refused
        duration = np.where(v0 != 0, np.abs(v0) / a_max, 0.0)
        distance = 0.5 * np.abs(v0) * duration
    too_long = ~((duration <= _MAX_BRAKE) & (distance <= _MAX_BRAKE))
    if too_long.any():
        k = int(np.argmax(too_long))
        raise TrajectoryError(f"max_acceleration: joint {k}: braking from {v0[k]:.6g} rad/s at "
                              f"{a_max[k]:.6g} rad/s^2 lasts {duration[k]:.6g} s over "
                              f"{distance[k]:.6g} rad, beyond {_MAX_BRAKE:g}",
                              reason="too_long", field="max_acceleration", joint=k,
                              value=float(a_max[k]), limit=_MAX_BRAKE)
    deceleration = -np.sign(v0) * np.where(np.isfinite(a_max), a_max, 0.0)
    times = np.stack([np.zeros_like(duration), duration])  # one piece per joint
    coeffs = np.stack([q0, v0, 0.5 * deceleration], axis=-1)[None]
    q_rest = q0 + 0.5 * v0 * duration
    return Trajectory("stop", PiecewisePolynomial(times.T, coeffs, q_rest, np.zeros_like(q0)),
                      np.stack([q0, q_rest]), times, 1.0)
