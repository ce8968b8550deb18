"""What the node streams, and how a joint goal becomes it. No ROS imports: the node converts
messages to these plain values. Radians and seconds; times are seconds on the node's clock
measured from the stream's epoch.

A `Motion` layers trajectories in time: each `Part` drives some joints from its start time on,
and a later part takes over the joints it names. Before the first part, and for joints no part
drives, the motion holds `hold_positions`.
"""

from dataclasses import dataclass, field, replace

import numpy as np

from .bounds import check_bounds, check_times
from .errors import GoalRejected, TrajectoryError
from .interpolation import plan, stop
from .limits import LIMIT_TOLERANCE


@dataclass(frozen=True)
class Part:
    start: float          # seconds
    joints: np.ndarray    # indices into the node's joints
    trajectory: object    # an interpolation.Trajectory (joint goals, brakes) or a
    #                       cartesian.CartesianTrajectory: duration, sample(t), knot_times

    @property
    def end(self):
        return self.start + self.trajectory.duration


@dataclass(frozen=True)
class Motion:
    hold_positions: np.ndarray            # (J,) rad, before any part
    parts: tuple = ()

    @property
    def end(self):
        return max((p.end for p in self.parts), default=-np.inf)

    def moved(self, start, new_start):
        """The same motion with what happens from `start` on moved to `new_start` (seconds):
        each part keeps its offset from `start`."""
        return replace(self, parts=tuple(replace(p, start=new_start + (p.start - start))
                                         for p in self.parts))

    def sample(self, t):
        """State at time t (seconds): position, velocity, acceleration, each (J,)."""
        q = self.hold_positions.copy()
        qd = np.zeros_like(q)
        qdd = np.zeros_like(q)
        for part in self.parts:
            if t >= part.start:
                pq, pqd, pqdd = part.trajectory.sample([t - part.start])
                q[part.joints], qd[part.joints], qdd[part.joints] = pq[0], pqd[0], pqdd[0]
        return q, qd, qdd


@dataclass(frozen=True)
class Settings:
    """How goals are planned (the node's planning parameters). max_duration bounds every plan,
    and so the work of planning and checking it (seconds, finite)."""
    interpolator: str = "quintic"
    blend_acceleration: np.ndarray = None  # (J,) rad/s^2, None: max_acceleration
    pass_through: bool = False
    on_limit: str = "scale"
    synchronize: bool = True
    goal_position_tolerance: float = 0.01  # rad (MoveIt's start tolerance)
    max_points: int = 10_000
    max_duration: float = 600.0            # s, the longest motion a goal may make
    allow_nonzero_velocity_at_trajectory_end: bool = False  # then brake to rest after the end

    def __post_init__(self):
        check_bounds(self)


@dataclass(frozen=True)
class JointGoal:
    """A goal as the message carries it: named joints, points, time_from_start (seconds)."""
    joint_names: list
    positions: list                      # per point, a sequence of len(joint_names)
    times: list                          # per point, seconds
    velocities: list = field(default=None)      # per point, sequences (may be empty)
    accelerations: list = field(default=None)


def check_joint_goal(goal, all_joint_names, limits, settings):
    """What can be checked of a joint goal without planning it: the message's shapes and
    values, the knots against the position limits, the times, the end at rest, and the knot
    velocities and accelerations against the limits. Returns the arrays (seconds, radians);
    raises GoalRejected. The node checks goals superseded before planning this way too."""
    index, knots, times, velocities, accelerations = _goal_arrays(goal, all_joint_names,
                                                                  settings)
    bad = np.argwhere((knots < limits.lower[index]) | (knots > limits.upper[index]))
    if len(bad):
        i, k = (int(x) for x in bad[0])
        value, joint = knots[i, k], all_joint_names[index[k]]
        limit = limits.lower[index[k]] if value < limits.lower[index[k]] else limits.upper[index[k]]
        raise GoalRejected("position_limit", f"points[{i}].positions[{k}] (joint {joint}): "
                                             f"{value:.6g} rad is outside the limit "
                                             f"{limit:.6g} rad")
    if times is not None:
        check_times(times, settings.max_duration)
        used = 1 if times[0] == 0.0 else 0  # a first point at time 0 only says where to start
        _check_end_at_rest(velocities, accelerations, index, all_joint_names, settings)
        _check_knot_limits(velocities, accelerations, used, times[-1], index, all_joint_names,
                           limits, settings)
    return index, knots, times, velocities, accelerations


def plan_joint_goal(goal, all_joint_names, motion, start, limits, settings, sample_period):
    """The Motion that carries out `goal` from time `start` (seconds), continuing `motion`.

    The state of `motion` at `start` is the first knot: the named joints plan from its position,
    velocity and (quintic) acceleration; joints left out hold, or brake to rest if they move.
    If no plan can start from that state within the limits, the named joints brake first and the
    goal is planned from where they stop. The work is bounded by settings.max_duration: a goal
    that cannot be done within it is `too_long` before it is planned (`check_times`,
    `_check_knot_limits`, `_check_travel`), and a plan that lasts longer, brakes included,
    before it is sampled. A goal ends at rest (`_check_end_at_rest`), or with
    allow_nonzero_velocity_at_trajectory_end brakes to rest after its last point
    (`_end_brakes`). Raises GoalRejected.
    """
    index, knots, times, velocities, accelerations = check_joint_goal(goal, all_joint_names,
                                                                      limits, settings)
    q0, v0, a0 = motion.sample(start)
    _check_travel(knots, q0[index], v0[index], index, all_joint_names, limits, settings)
    if times is not None:
        if times[0] == 0.0:
            gap = np.abs(knots[0] - q0[index])
            k = int(np.argmax(gap))
            if gap[k] > settings.goal_position_tolerance:
                raise GoalRejected(
                    "start_mismatch", f"points[0] at time_from_start 0: joint "
                    f"{all_joint_names[index[k]]} is at {q0[index[k]]:.6g} rad, the point says "
                    f"{knots[0, k]:.6g} rad (goal_position_tolerance "
                    f"{settings.goal_position_tolerance:g} rad); the node never jumps")
            knots, times = knots[1:], times[1:]
            velocities = None if velocities is None else velocities[1:]
            accelerations = None if accelerations is None else accelerations[1:]
        times = np.concatenate([[0.0], times])
    knots = np.vstack([q0[index], knots])
    start_rows = np.zeros((1, len(index)))
    if velocities is not None:  # row 0 is the start state, given below
        velocities = np.vstack([start_rows, velocities])
    if accelerations is not None:
        accelerations = np.vstack([start_rows, accelerations])
    method = settings.interpolator

    # Limits as small as 1e-300 overflow to inf or NaN in the planner; such a plan is too long
    # (check_motion_duration), so numpy need not warn on the way.
    @np.errstate(all="ignore")
    def planned(start_positions, start_velocity=None, start_acceleration=None):
        return plan(np.vstack([start_positions, knots[1:]]), times, method=method,
                    velocities=velocities, accelerations=accelerations,
                    blend_acceleration=None if settings.blend_acceleration is None
                    else settings.blend_acceleration[index],
                    pass_through=settings.pass_through and method == "lspb",
                    max_velocity=limits.velocity[index],
                    max_acceleration=limits.acceleration[index], on_limit=settings.on_limit,
                    synchronize=settings.synchronize,
                    start_velocity=None if method == "linear" else start_velocity,
                    start_acceleration=start_acceleration if method in ACCELERATION_STARTS
                    else None,
                    max_jerk=None if method != "jerk_limited" or limits.jerk is None
                    else limits.jerk[index])

    parts = []
    left_out = np.ones(len(all_joint_names), dtype=bool)
    left_out[index] = False
    others = np.flatnonzero(left_out)
    jerk_limited = method == "jerk_limited"
    if len(others) and np.any((v0[others] != 0) | (a0[others] != 0)):
        parts.append(Part(start, others, brake(q0, v0, a0, limits, others, jerk_limited)))
    try:
        try:
            trajectory = planned(q0[index], v0[index], a0[index])
            goal_start = start
        except TrajectoryError as error:
            if error.reason != "start_state":
                raise
            braking = brake(q0, v0, a0, limits, index, jerk_limited)
            parts.append(Part(start, index, braking))
            goal_start = start + braking.duration
            trajectory = planned(braking.knot_positions[-1])
    except TrajectoryError as error:
        raise GoalRejected(error.reason, _goal_detail(error, index, all_joint_names)) from None
    parts.append(Part(goal_start, index, trajectory))
    if velocities is not None and velocities[-1].any():  # allowed: brake after the end
        parts += _end_brakes(trajectory, goal_start, index, limits)
    result = Motion(q0, tuple(parts))
    check_motion_duration(result, start, trajectory.time_scale, settings.max_duration)
    _check_position_limits(result, start, limits, all_joint_names, sample_period)
    return result


def brake_motion(motion, start, limits, jerk_limited=False):
    """Bring every joint of `motion` to rest from its state at `start` (cancel)."""
    q0, v0, a0 = motion.sample(start)
    joints = np.arange(len(q0))
    return Motion(q0, (Part(start, joints, brake(q0, v0, a0, limits, joints, jerk_limited)),))


ACCELERATION_STARTS = ("quintic", "jerk_limited")
"""The methods that plan from a start acceleration (the others start from position and
velocity: at a preemption their acceleration steps)."""


def brake(q, v, a, limits, joints, jerk_limited):
    """A trajectory that brings `joints` (indices) from the state (q, v, a) (J,) each to rest:
    at max_acceleration (`stop`; the acceleration steps), or with jerk_limited (given
    limits.jerk) time-optimally under max_acceleration and max_jerk with a continuous
    acceleration (`jerk.brake`)."""
    if jerk_limited and limits.jerk is not None:
        from .jerk import brake as jerk_brake
        return jerk_brake(q[joints], v[joints], a[joints], limits.acceleration[joints],
                          limits.jerk[joints])
    return stop(q[joints], v[joints], limits.acceleration[joints])


def _goal_arrays(goal, names, settings):
    """Validate the message's shapes and values; return the arrays (seconds, radians)."""
    if not goal.joint_names:
        raise GoalRejected("empty_joint_names", "joint_names is empty")
    position = {name: i for i, name in enumerate(names)}
    seen = set()
    for k, name in enumerate(goal.joint_names):
        if name not in position:
            raise GoalRejected("unknown_joint", f"joint_names[{k}]: unknown joint {name!r}; this "
                                                f"node has {', '.join(names)}")
        if name in seen:
            raise GoalRejected("duplicate_joint", f"joint_names[{k}]: {name!r} appears twice")
        seen.add(name)
    index = np.array([position[name] for name in goal.joint_names])
    n = len(goal.positions)
    if n == 0:
        raise GoalRejected("no_points", "points is empty")
    if n > settings.max_points:
        raise GoalRejected("too_many_points", f"points: {n} points, more than max_points "
                                              f"{settings.max_points}")
    if len(goal.times) != n:
        raise GoalRejected("invalid_input", f"time_from_start: {len(goal.times)} values for {n} "
                                            f"points")
    j = len(index)
    knots = np.empty((n, j))
    for i, positions in enumerate(goal.positions):
        if len(positions) != j:
            raise GoalRejected("positions_length", f"points[{i}].positions has {len(positions)} "
                                                   f"values for {j} joint_names")
        knots[i] = positions
    optional = {}
    for field_name, rows in (("velocities", goal.velocities), ("accelerations",
                                                               goal.accelerations)):
        rows = rows or [[]] * n
        if len(rows) != n:
            raise GoalRejected(f"{field_name}_length", f"{field_name}: {len(rows)} rows for {n} "
                                                       f"points")
        present = [len(r) > 0 for r in rows]
        for i, row in enumerate(rows):
            if present[i] and len(row) != j:
                raise GoalRejected(f"{field_name}_length", f"points[{i}].{field_name} has "
                                                           f"{len(row)} values for {j} joint_names")
        if any(present) and not all(present):
            i = present.index(False)
            raise GoalRejected(f"{field_name}_length", f"points[{i}].{field_name} is empty while "
                                                       f"other points have {field_name}")
        optional[field_name] = np.array(rows, dtype=float) if all(present) else None
    times = np.array(goal.times, dtype=float)
    for field_name, values in (("positions", knots), ("velocities", optional["velocities"]),
                               ("accelerations", optional["accelerations"]),
                               ("time_from_start", times)):
        if values is not None and not np.all(np.isfinite(values)):
            at = np.argwhere(~np.isfinite(values))[0]
            where = f"points[{at[0]}].{field_name}" + (f"[{at[1]}]" if len(at) > 1 else "")
            raise GoalRejected("not_finite", f"{where}: {values[tuple(at)]} is not finite")
    if np.any(times < 0):
        i = int(np.argmax(times < 0))
        raise GoalRejected("negative_time", f"points[{i}].time_from_start: {times[i]:g} s is "
                                            f"negative")
    if np.all(times == 0):
        if optional["velocities"] is not None or optional["accelerations"] is not None:
            raise GoalRejected("invalid_input", "velocities/accelerations need time_from_start: "
                                                "with all times 0 the timing comes from the limits")
        return index, knots, None, None, None
    steps = np.diff(times)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0)) + 1
        raise GoalRejected("time_not_increasing", f"points[{i}].time_from_start: {times[i]:g} s "
                                                  f"is not after points[{i - 1}] "
                                                  f"({times[i - 1]:g} s)")
    if times[0] == 0 and n == 1:
        raise GoalRejected("time_not_increasing", "points[0] at time_from_start 0 is the only "
                                                  "point: nothing to move to")
    return index, knots, times, optional["velocities"], optional["accelerations"]


def _check_travel(knots, position, velocity, index, names, limits, settings):
    """A knot farther from its joint's position (rad) than 2 max_duration times max_velocity
    (or the joint's speed now, if faster), beyond the distance it takes to stop, cannot be
    reached within max_duration: too long. Every method passes through each knot (LSPB within
    a quarter of that distance), so the factor 2 leaves room; the check keeps the planner's
    numbers finite for continuous joints, whose positions have no limits."""
    speed = np.maximum(limits.velocity[index], np.abs(velocity))
    with np.errstate(over="ignore", invalid="ignore"):  # 1e308 - -1e308: inf, far
        reach = 2 * speed * settings.max_duration + velocity ** 2 / (
            2 * limits.acceleration[index])
        far = np.abs(knots - position) > reach
    if far.any():
        i, k = (int(x) for x in np.argwhere(far)[0])
        distance = abs(knots[i, k] - position[k])
        raise GoalRejected("too_long", f"points[{i}].positions[{k}] (joint {names[index[k]]}): "
                                       f"{knots[i, k]:.6g} rad is {distance:.6g} rad from where "
                                       f"the joint is ({position[k]:.6g} rad); "
                                       f"at max_velocity {limits.velocity[index[k]]:.6g} rad/s "
                                       f"that takes longer than max_duration "
                                       f"{settings.max_duration:g} s")


def _check_end_at_rest(velocities, accelerations, index, names, settings):
    """A goal ends at rest: a last point with a velocity or acceleration that is not 0 is
    refused, unless allow_nonzero_velocity_at_trajectory_end (then the joints brake after it,
    `_end_brakes`)."""
    if settings.allow_nonzero_velocity_at_trajectory_end:
        return
    for field_name, rows, unit in (("velocities", velocities, "rad/s"),
                                   ("accelerations", accelerations, "rad/s^2")):
        if rows is not None and np.any(rows[-1] != 0):
            k = int(np.argmax(rows[-1] != 0))
            raise GoalRejected("nonzero_end_velocity", f"points[{len(rows) - 1}].{field_name}"
                                                       f"[{k}] (joint {names[index[k]]}): "
                                                       f"{rows[-1, k]:.6g} {unit} at the last "
                                                       f"point; a goal ends at rest (allow_"
                                                       f"nonzero_velocity_at_trajectory_end "
                                                       f"is false)")


def _check_knot_limits(velocities, accelerations, used, duration, index, names, limits,
                       settings):
    """Given knot velocities and accelerations (points `used` on) against the limits, before
    anything is planned. The plan's peaks are at least these values, so with on_limit "reject"
    one above its limit is refused as the planner would; with "scale" a stretch of time by k
    makes them v/k and a/k^2, so the plan lasts at least `duration` (s) times
    max(|v| / max_velocity, sqrt(|a| / max_acceleration)), which must not exceed max_duration."""
    worst = None  # (stretch, field, point, joint, value, limit, unit)
    for field_name, kind, rows, limit, power, unit in (
            ("velocities", "velocity", velocities, limits.velocity[index], 1, "rad/s"),
            ("accelerations", "acceleration", accelerations, limits.acceleration[index], 2,
             "rad/s^2")):
        if rows is None or len(rows) <= used:
            continue
        with np.errstate(over="ignore"):  # 1e308 / 1e-3: inf, above any limit
            ratio = np.abs(rows[used:]) / limit
        i, k = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if not ratio[i, k] > 1 + LIMIT_TOLERANCE:
            continue
        value = rows[used + i, k]
        if settings.on_limit == "reject":
            raise GoalRejected(f"{kind}_limit", f"points[{used + i}].{field_name}[{k}] (joint "
                                                f"{names[index[k]]}): {value:.6g} {unit} is above "
                                                f"max_{kind} {limit[k]:.6g} {unit} "
                                                f"(on_limit='reject')")
        stretch = (ratio[i, k] / (1 + LIMIT_TOLERANCE)) ** (1 / power)
        if worst is None or stretch > worst[0]:
            worst = (stretch, field_name, used + i, k, value, limit[k], unit, kind)
    if worst is not None and not duration * worst[0] <= settings.max_duration:
        stretch, field_name, i, k, value, limit, unit, kind = worst
        raise GoalRejected("too_long", f"points[{i}].{field_name}[{k}] (joint {names[index[k]]}):"
                                       f" {value:.6g} {unit} needs time stretched {stretch:.4g}x "
                                       f"to fit max_{kind} {limit:.6g} {unit}, so the goal "
                                       f"would last {duration * stretch:.6g} s, more than "
                                       f"max_duration {settings.max_duration:g} s")


def _end_brakes(trajectory, goal_start, index, limits):
    """Parts that bring the joints still moving at the end of `trajectory` (started at
    `goal_start` s) to rest within max_acceleration (`stop`), each from its own arrival: the
    velocity goes on from the one the last segment arrives with, d/dt sum c_k t^k at its end,
    so it does not step."""
    arrivals = trajectory.knot_times[-1]
    velocity = np.empty(len(index))  # rad/s, at each joint's arrival
    for k in range(len(index)):
        breaks, coefficients = trajectory.polynomials(k)
        powers = (breaks[-1] - breaks[-2]) ** np.arange(coefficients.shape[1] - 1)
        velocity[k] = coefficients[-1, 1:] @ (np.arange(1, len(powers) + 1) * powers)
    parts = []
    for arrival in np.unique(arrivals[velocity != 0]):
        joints = np.flatnonzero((arrivals == arrival) & (velocity != 0))
        parts.append(Part(goal_start + arrival, index[joints],
                          stop(trajectory.knot_positions[-1, joints], velocity[joints],
                               limits.acceleration[index[joints]])))
    return parts


def check_motion_duration(motion, start, time_scale, max_duration):
    """A motion (brakes included) that lasts longer than max_duration from `start` is too long,
    checked before its positions are sampled (NaN counts as too long)."""
    duration = motion.end - start
    if not duration <= max_duration:
        raise GoalRejected("too_long", f"the plan lasts {duration:.6g} s"
                                       + (f" (time stretched {time_scale:.4g}x to fit the limits)"
                                          if time_scale > 1 else "")
                                       + f", more than max_duration {max_duration:g} s")


def _goal_detail(error, index, names):
    """A core error's message with joint indices of the goal replaced by the joint's name."""
    text = str(error)
    if error.joint is not None and error.joint < len(index):
        text = text.replace(f"joint {error.joint}", f"joint {names[index[error.joint]]}")
    return text


POSITION_ROUNDING = 1e-12
"""rad: how far past a joint limit a sampled position may be by rounding alone."""


SAMPLE_CHUNK = 1 << 16
"""Ticks sampled at once by the position check: its memory is bounded by this, not by the
motion's duration (which `check_motion_duration` bounds, and with it the time)."""


def _check_position_limits(motion, start, limits, names, sample_period):
    """Reject a motion whose positions leave the joint limits between the knots (overshoot) at
    a tick of the stream. A part whose position bounds (the convex hulls of its segments) stay
    within the limits has no such tick: only the others are sampled, SAMPLE_CHUNK ticks at a
    time."""
    end = motion.end
    if not np.isfinite(end):
        return
    t = None
    for part in motion.parts:
        low, high = limits.lower[part.joints], limits.upper[part.joints]
        lowest, highest = part.trajectory.position_bounds()
        if ((lowest >= low - POSITION_ROUNDING).all()
                and (highest <= high + POSITION_ROUNDING).all()):
            continue
        if t is None:
            t = np.arange(start, end + sample_period, sample_period)
        for first in range(0, len(t), SAMPLE_CHUNK):
            ticks = t[first:first + SAMPLE_CHUNK]
            q = part.trajectory.sample(np.clip(ticks - part.start, 0, None))[0]
            bad = np.argwhere((q < low - POSITION_ROUNDING) | (q > high + POSITION_ROUNDING))
            if len(bad):
                i, k = (int(x) for x in bad[0])
                raise GoalRejected("position_limit", f"the trajectory leaves the limits of joint "
                                                     f"{names[part.joints[k]]} at t = "
                                                     f"{ticks[i] - start:.3f} s ({q[i, k]:.6g} "
                                                     f"rad, limits {low[k]:.6g}..{high[k]:.6g} "
                                                     f"rad)")
