"""Bounded, total planning in the ROS-free core (issue 10): every goal either gives a Motion
within the limits and max_duration, or a GoalRejected with a documented reason (never
`internal`), with bounded memory; goals end at rest unless allowed, then brake without a step.

Memory is measured with tracemalloc (numpy reports its buffers to it), not time: a plan whose
work grew with a number in the goal would allocate in proportion to it."""

import math
import tracemalloc
from contextlib import contextmanager

import numpy as np
import pinocchio
import pytest
from hypothesis import HealthCheck, given, settings as hypothesis_settings, strategies as st

from trajectory_server import cartesian as cartesian_module
from trajectory_server.cartesian import (PASS_THROUGH_MAX_POSES, CartesianSettings,
                                        plan_cartesian_motion, tip_pose)
from trajectory_server.errors import REASONS, GoalRejected
from trajectory_server.interpolation import METHODS, plan
from trajectory_server.limits import Limits
from trajectory_server.motion import JointGoal, Motion, Settings, brake_motion, plan_joint_goal
from trajectory_server.robot import load_robot

ROBOT = load_robot("panda")
NAMES = list(ROBOT.joint_names)
J = len(NAMES)
LIMITS = Limits(ROBOT.lower.copy(), ROBOT.upper.copy(), ROBOT.max_velocity.copy(),
                ROBOT.max_acceleration.copy())
HOME = ROBOT.home.copy()
TICK = 1e-3  # s, the stream at 1 kHz
PERIOD = 0.01  # s, the node's default 100 Hz, for the many goals of the property tests
MEMORY_BOUND = 64 * 2 ** 20  # bytes a small goal may allocate while it is planned
EDGES = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e30, -1e30, 1e10, 1e6, 1e-300, -1e-300,
         5e-324, 0.0, -0.0]


def at_rest():
    return Motion(HOME.copy())


def moving():
    """A motion that is under way: home to home + 0.3 rad on every joint, quintic from the
    limits, and a time inside it (s)."""
    goal = JointGoal(NAMES, [list(HOME + 0.3)], [0.0])
    motion = plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS, Settings(), TICK)
    return motion, 0.4 * motion.end


def one_point(field, value, **settings):
    """The issue's goal: all 7 joints, one point 2 s away, `field` (velocities or
    accelerations) 0 except `value` at joint 1."""
    row = [0.0] * J
    row[1] = value
    rows = {"velocities": None, "accelerations": None, field: [row]}
    goal = JointGoal(NAMES, [list(HOME + 0.1)], [2.0], rows["velocities"],
                     rows["accelerations"])
    return plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS, Settings(**settings), TICK)


@contextmanager
def bounded_memory():
    """The peak memory allocated inside (tracemalloc) stays below MEMORY_BOUND."""
    tracemalloc.start()
    try:
        yield
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < MEMORY_BOUND, f"{peak / 2 ** 20:.0f} MiB"


def assert_documented(rejection):
    assert rejection.reason in REASONS and rejection.reason != "internal", rejection


def rejected(call, *args, **kwargs):
    """The GoalRejected a call raises (a documented reason), within bounded memory."""
    with bounded_memory(), pytest.raises(GoalRejected) as caught:
        call(*args, **kwargs)
    assert_documented(caught.value)
    return caught.value


def planned_or_rejected(call, *args, **kwargs):
    """What a call returns, or None where it raises GoalRejected with a documented reason;
    within bounded memory either way."""
    with bounded_memory():
        try:
            return call(*args, **kwargs)
        except GoalRejected as rejection:
            assert_documented(rejection)
    return None


# --- the goals -----------------------------------------------------------------------

@pytest.mark.parametrize("field", ["velocities", "accelerations"])
@pytest.mark.parametrize("value", [1e30, -1e30, 1e308, -1e308, 1e10, 1e6, 0.5])
def test_a_last_point_that_moves_is_nonzero_end_velocity(field, value):
    error = rejected(one_point, field, value)
    assert error.reason == "nonzero_end_velocity"
    assert f"points[0].{field}[1] (joint {NAMES[1]})" in error.detail
    assert f"{value:.6g}" in error.detail


@pytest.mark.parametrize("field, kind, limit", [
    ("velocities", "velocity", LIMITS.velocity[1]),
    ("accelerations", "acceleration", LIMITS.acceleration[1])])
@pytest.mark.parametrize("value", [1e30, -1e308, 1e10, 1e6])
def test_knot_values_above_the_limits(field, kind, limit, value):
    """Allowed to end moving: with on_limit reject, a knot value above its limit is refused
    naming it; with scale, the stretch it forces (|v| / v_max, sqrt(|a| / a_max)) over 2 s is
    longer than max_duration."""
    error = rejected(one_point, field, value, on_limit="reject",
                     allow_nonzero_velocity_at_trajectory_end=True)
    assert error.reason == f"{kind}_limit"
    assert f"points[0].{field}[1] (joint {NAMES[1]})" in error.detail
    assert f"{limit:.6g}" in error.detail
    error = rejected(one_point, field, value, allow_nonzero_velocity_at_trajectory_end=True)
    assert error.reason == "too_long"
    stretch = abs(value) / limit if kind == "velocity" else math.sqrt(abs(value) / limit)
    assert f"{2.0 * stretch:.6g} s" in error.detail and "max_duration 600 s" in error.detail


def test_a_knot_value_whose_stretch_fits_max_duration_is_planned():
    """Joint 0 ends 1 rad on at 1.5 x max_velocity: a stretch of at least 1.5 over 2 s fits
    600 s."""
    end, velocity = HOME.copy(), np.zeros(J)
    end[0] += 1.0
    velocity[0] = 1.5 * LIMITS.velocity[0]
    goal = JointGoal(NAMES, [end.tolist()], [2.0], [velocity.tolist()])
    motion = plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS,
                             Settings(allow_nonzero_velocity_at_trajectory_end=True), TICK)
    assert motion.parts[0].trajectory.time_scale >= 1.5 * (1 - 1e-12)


def test_a_last_point_after_max_duration_is_too_long():
    goal = JointGoal(NAMES, [list(HOME + 0.1)], [601.0])
    error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, LIMITS, Settings(), TICK)
    assert error.reason == "too_long"
    assert "points[0].time_from_start: 601 s" in error.detail and "600 s" in error.detail
    plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS, Settings(max_duration=601.0), TICK)


def test_a_step_of_one_nanosecond_is_planned_and_less_is_not():
    """At 599 s, sec + nanosec * 1e-9 puts a 1 ns step at 0.99999e-9 s: it is the field's
    resolution, planned; 0.4 ns is no message's step."""
    for step, planned in ((1e-9, True), (0.4e-9, False)):
        goal = JointGoal(NAMES[:1], [[HOME[0] + 0.1], [HOME[0] + 0.1]], [599.0, 599.0 + step])
        if planned:
            plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS, Settings(), 0.01)
        else:
            error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, LIMITS, Settings(),
                             0.01)
            assert error.reason == "time_not_increasing" and "points[1]" in error.detail


@pytest.mark.parametrize("timed", [True, False])
def test_a_plan_longer_than_max_duration_is_refused_before_it_is_sampled(timed):
    """0.1 rad under an acceleration limit of 1e-12 rad/s^2 (the core's smallest): the plan
    lasts at least 2 sqrt(0.1 / 1e-12) ~ 6e5 s, and is refused without sampling the position
    check's 6e7 ticks."""
    goal = JointGoal(NAMES, [list(HOME + 0.1)], [2.0 if timed else 0.0])
    limits = Limits(LIMITS.lower, LIMITS.upper, LIMITS.velocity, np.full(J, 1e-12))
    error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, limits,
                     Settings(max_duration=60.0), TICK)
    assert error.reason == "too_long" and "max_duration 60 s" in error.detail
    assert float(error.detail.split("lasts ")[1].split(" s")[0]) >= 2 * math.sqrt(0.1 / 1e-12)


@pytest.mark.parametrize("velocity", [1e-300, 1e-6])
def test_a_knot_farther_than_max_velocity_goes_in_max_duration_is_too_long(velocity):
    """0.1 rad at 1e-300 (or 1e-6) rad/s takes 1e299 (1e5) s: refused before planning, naming
    the knot."""
    goal = JointGoal(NAMES, [list(HOME + 0.1)], [2.0])
    limits = Limits(LIMITS.lower, LIMITS.upper, np.full(J, velocity), LIMITS.acceleration)
    error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, limits,
                     Settings(max_duration=60.0), TICK)
    assert error.reason == "too_long"
    assert f"points[0].positions[0] (joint {NAMES[0]})" in error.detail
    assert "0.1 rad from where the joint is" in error.detail


def test_the_brake_before_a_goal_counts_toward_max_duration():
    """From a motion under way with a tiny acceleration limit, the brake alone lasts
    v0 / a_max: more than max_duration."""
    motion, start = moving()
    v0 = motion.sample(start)[1]
    limits = Limits(LIMITS.lower, LIMITS.upper, LIMITS.velocity, np.full(J, 1e-6))
    goal = JointGoal(NAMES[:1], [[HOME[0]]], [0.0])
    error = rejected(plan_joint_goal, goal, NAMES, motion, start, limits, Settings(), TICK)
    assert error.reason == "too_long"
    assert float(error.detail.split("lasts ")[1].split(" s")[0]) >= np.abs(v0).max() / 1e-6


def test_a_brake_from_tiny_limits_is_total():
    """Cancel never fails: it brakes at whatever acceleration limit is in force."""
    motion, start = moving()
    limits = Limits(LIMITS.lower, LIMITS.upper, LIMITS.velocity, np.full(J, 1e-300))
    brake = brake_motion(motion, start, limits)
    q, v, _ = brake.sample(start + 1.0)
    np.testing.assert_allclose(v, motion.sample(start)[1], rtol=1e-12)


@pytest.mark.parametrize("field", ["velocities", "accelerations"])
def test_rows_for_other_points_are_a_length_error(field):
    kwargs = {"velocities": None, "accelerations": None, field: [[0.0] * J] * 2}
    goal = JointGoal(NAMES, [list(HOME + 0.1)], [2.0], **kwargs)
    error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, LIMITS, Settings(), TICK)
    assert error.reason == f"{field}_length" and "2 rows for 1 points" in error.detail


def test_a_time_per_point():
    goal = JointGoal(NAMES, [list(HOME + 0.1)] * 2, [1.0])
    error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, LIMITS, Settings(), TICK)
    assert error.reason == "invalid_input" and "time_from_start" in error.detail


def test_a_huge_count_is_refused_before_it_is_read():
    goal = JointGoal(NAMES, [HOME.tolist()] * 100_001, [0.0] * 100_001)
    error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, LIMITS, Settings(), TICK)
    assert error.reason == "too_many_points" and "100001 points" in error.detail


@pytest.mark.parametrize("name, value", [("max_duration", 0.0), ("max_duration", math.inf),
                                         ("max_duration", math.nan), ("max_duration", -1.0),
                                         ("max_points", 0), ("max_points", 1.5)])
def test_settings_bound_every_goal(name, value):
    with pytest.raises(ValueError, match=name):
        Settings(**{name: value})


# --- ending at rest --------------------------------------------------------------------------

@pytest.mark.parametrize("method, synchronize", [("quintic", True), ("cubic", True),
                                                 ("spline", True), ("quintic", False)])
def test_a_goal_allowed_to_end_moving_brakes_to_rest_after_its_last_point(method, synchronize):
    """The 1 kHz stream of such a goal: the velocity continues through the last point (no step),
    then falls to 0 at |a| = max_acceleration; each joint stops v^2 / (2 a_max) past its last
    point. Its end velocity is the given one (no stretch here: 0.4 of the limits in 2 s)."""
    end_velocity = 0.4 * LIMITS.velocity * np.array([1, -1, 1, -1, 1, -1, 0.0])
    end_acceleration = np.zeros(J) if method == "quintic" else None
    goal = JointGoal(NAMES, [list(HOME + 0.2 * np.sign(end_velocity))], [2.0],
                     [end_velocity.tolist()],
                     None if end_acceleration is None else [end_acceleration.tolist()])
    motion = plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS,
                             Settings(interpolator=method, synchronize=synchronize,
                                      allow_nonzero_velocity_at_trajectory_end=True), TICK)
    trajectory = motion.parts[0].trajectory
    assert trajectory.time_scale == 1.0
    ticks = np.arange(0.0, motion.end + 0.1, TICK)
    q, v, a = (np.array(x) for x in zip(*(motion.sample(t) for t in ticks)))
    arrivals = trajectory.knot_times[-1]  # per joint, s
    for k in range(J):
        last = int(np.searchsorted(ticks, arrivals[k]))  # the first tick at or after it
        before, after = v[last - 1, k], v[last, k]
        # continuous: the step across the end is one tick of the (bounded) acceleration
        assert abs(after - before) <= LIMITS.acceleration[k] * TICK * (1 + 1e-6) + 1e-9
        assert np.all(np.abs(a[last:, k]) <= LIMITS.acceleration[k] * (1 + 1e-12))
        assert np.all(np.abs(v[last:, k]) <= abs(end_velocity[k]) + 1e-9)
        assert v[-1, k] == 0.0
        distance = end_velocity[k] ** 2 / (2 * LIMITS.acceleration[k])
        assert q[-1, k] - goal.positions[0][k] == pytest.approx(
            math.copysign(distance, end_velocity[k]), abs=1e-12)


def test_ending_at_rest_is_the_same_plan_as_before():
    """A goal that ends at rest gets no brake part, whatever the setting."""
    goal = JointGoal(NAMES, [list(HOME + 0.1), list(HOME + 0.2)], [1.0, 2.0],
                     [[0.1] * J, [0.0] * J])
    plans = [plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS,
                             Settings(interpolator="cubic",
                                      allow_nonzero_velocity_at_trajectory_end=allow), TICK)
             for allow in (False, True)]
    assert [len(m.parts) for m in plans] == [1, 1]
    ticks = np.arange(0.0, 2.1, 0.01)
    np.testing.assert_array_equal(*(m.parts[0].trajectory.sample(ticks) for m in plans))


def test_a_brake_after_the_end_that_leaves_the_limits_is_refused():
    """Joint 0 ends 0.05 rad below its upper limit at 2 rad/s: its brake needs
    4 / (2 * 15) = 0.13 rad, past the limit."""
    end = HOME.copy()
    end[0] = LIMITS.upper[0] - 0.05
    velocity = np.zeros(J)
    velocity[0] = 2.0
    goal = JointGoal(NAMES, [end.tolist()], [3.0], [velocity.tolist()])
    error = rejected(plan_joint_goal, goal, NAMES, at_rest(), 0.0, LIMITS,
                     Settings(interpolator="cubic",
                              allow_nonzero_velocity_at_trajectory_end=True), TICK)
    assert error.reason == "position_limit" and NAMES[0] in error.detail


# --- every goal: a Motion within the limits, or a documented reason ---------------------------

STEP_EDGES = [5e-324, 1e-300, 1e-9, 1e-3, 1e3, 1e30, 1e308, 0.0, -1.0, math.nan, math.inf]


@st.composite
def joint_goals(draw):
    """A goal with valid fields (within the limits, rising times), then up to three of them
    made hostile: an edge value, a step of time, a wrong length, a bad name."""
    count = draw(st.integers(1, 4))
    joints = draw(st.lists(st.sampled_from(list(range(J))), min_size=1, max_size=J, unique=True))
    names = [NAMES[k] for k in joints]
    positions = [[draw(st.floats(ROBOT.lower[k], ROBOT.upper[k])) for k in joints]
                 for _ in range(count)]
    timed = draw(st.booleans())
    steps = [draw(st.floats(0.05, 3.0)) for _ in range(count)]
    rows = {}
    for field in ("velocities", "accelerations"):
        rows[field] = None
        if timed and draw(st.booleans()):
            rows[field] = [[draw(st.floats(-3.0, 3.0)) for _ in joints] for _ in range(count)]
            if draw(st.booleans()):
                rows[field][-1] = [0.0] * len(joints)
    for _ in range(draw(st.integers(0, 3))):
        kind = draw(st.sampled_from(["positions", "velocities", "accelerations", "step", "time",
                                     "length", "name"]))
        i, k = draw(st.integers(0, count - 1)), draw(st.integers(0, len(joints) - 1))
        if kind == "positions" or (kind in rows and rows[kind] is not None):
            row = (positions if kind == "positions" else rows[kind])[i]
            row[k % max(len(row), 1):] = [draw(st.sampled_from(EDGES))]
        elif kind == "step":
            steps[i] = draw(st.sampled_from(STEP_EDGES))
            timed = True
        elif kind == "time":
            timed = "edge"
            edge_time = (i, draw(st.sampled_from(EDGES)))
        elif kind == "length":
            row = draw(st.sampled_from([positions] + [r for r in rows.values() if r]))
            row[i] = row[i][:-1] if draw(st.booleans()) else row[i] + [0.0]
        elif kind == "name":
            names[k] = draw(st.sampled_from(["", "panda_joint8", names[-1], "panda_finger_joint1"]))
    times = np.cumsum(steps).tolist() if timed else [0.0] * count
    if timed == "edge":
        times[edge_time[0]] = edge_time[1]
    return JointGoal(names, positions, times, rows["velocities"], rows["accelerations"])


@st.composite
def planning(draw):
    settings = Settings(
        interpolator=draw(st.sampled_from(METHODS)), on_limit=draw(st.sampled_from(
            ["scale", "reject"])), synchronize=draw(st.booleans()),
        pass_through=draw(st.booleans()), max_points=draw(st.sampled_from([3, 10_000])),
        max_duration=draw(st.sampled_from([600.0] * 4 + [1e-3, 2.0, 60.0])),
        allow_nonzero_velocity_at_trajectory_end=draw(st.booleans()))
    scale = np.array([draw(st.sampled_from([1.0] * 6 + [1e-300, 1e-6, 1e-3, 0.5]))
                      for _ in range(2)])
    limits = Limits(LIMITS.lower, LIMITS.upper, LIMITS.velocity * scale[0],
                    LIMITS.acceleration * scale[1])
    return settings, limits


def assert_within_limits(motion, start, limits, settings, start_velocity, period):
    """The whole within max_duration; every part's exact peaks within the limits (a brake from
    the start state at most that state's speed); positions inside the limits at the ticks
    start + k period, where each part drives its joints (until a later part takes them)."""
    assert motion.end - start <= settings.max_duration
    ticks = np.arange(start, motion.end + period, period)
    for n, part in enumerate(motion.parts):
        trajectory = part.trajectory
        velocity = np.maximum(limits.velocity[part.joints],
                              np.abs(start_velocity[part.joints]))
        assert np.all(trajectory.peak_velocity <= velocity * (1 + 1e-9))
        assert np.all(trajectory.peak_acceleration <= limits.acceleration[part.joints]
                      * (1 + 1e-9))
        q = trajectory.sample(np.clip(ticks - part.start, 0, None))[0]
        for k, joint in enumerate(part.joints):
            until = min([later.start for later in motion.parts[n + 1:]
                         if joint in later.joints], default=np.inf)
            driven = (ticks >= part.start) & (ticks < until)
            assert np.all(q[driven, k] >= limits.lower[joint] - 1e-9)
            assert np.all(q[driven, k] <= limits.upper[joint] + 1e-9)


@hypothesis_settings(max_examples=400, deadline=None, derandomize=True,
                     suppress_health_check=[HealthCheck.too_slow])
@given(goal=joint_goals(), plan_with=planning(), start_moving=st.booleans())
def test_every_joint_goal_is_planned_within_the_limits_or_rejected_with_a_reason(
        goal, plan_with, start_moving):
    settings, limits = plan_with
    motion, start = moving() if start_moving else (at_rest(), 0.0)
    result = planned_or_rejected(plan_joint_goal, goal, NAMES, motion, start, limits, settings,
                                 PERIOD)
    if result is not None:
        assert_within_limits(result, start, limits, settings, motion.sample(start)[1], PERIOD)


def test_plan_takes_the_same_numbers_it_did():
    """The checks add no arithmetic: a goal that ends at rest within the limits is the plan of
    `interpolation.plan` from the start state, bit for bit."""
    goal = JointGoal(NAMES, [list(HOME + 0.1), list(HOME - 0.1)], [1.0, 2.5])
    motion = plan_joint_goal(goal, NAMES, at_rest(), 0.0, LIMITS, Settings(), TICK)
    direct = plan(np.vstack([HOME, HOME + 0.1, HOME - 0.1]), [0.0, 1.0, 2.5],
                  max_velocity=LIMITS.velocity, max_acceleration=LIMITS.acceleration,
                  start_velocity=np.zeros(J), start_acceleration=np.zeros(J))
    ticks = np.arange(0.0, 2.6, TICK)
    np.testing.assert_array_equal(motion.parts[0].trajectory.sample(ticks), direct.sample(ticks))


# --- Cartesian goals -------------------------------------------------------------------------

def tip_goal(step=(0.1, 0.0, 0.0)):
    """The home tip pose moved by `step` metres: (position, quaternion xyzw)."""
    position, quaternion = tip_pose(ROBOT, HOME)
    return (position + np.asarray(step), quaternion)


def cartesian(poses, times=None, motion=None, start=0.0, **settings):
    return plan_cartesian_motion(ROBOT, np.arange(J), motion or at_rest(), start, poses, times, "",
                                 "", LIMITS, CartesianSettings(**settings), PERIOD)


def test_cartesian_goals_obey_max_points():
    error = rejected(cartesian, [tip_goal()] * 10_001)
    assert error.reason == "too_many_points" and "10001 poses" in error.detail
    error = rejected(cartesian, [tip_goal()] * 4, [1.0, 2.0, 3.0, 4.0], max_points=3)
    assert error.reason == "too_many_points" and "max_points 3" in error.detail


def test_pass_through_takes_a_bounded_number_of_poses():
    count = PASS_THROUGH_MAX_POSES + 1
    poses = [tip_goal((1e-3 * i, 0.0, 0.0)) for i in range(1, count + 1)]
    error = rejected(cartesian, poses, list(np.arange(1, count + 1) * 0.1), interpolator="lspb",
                     pass_through=True)
    assert error.reason == "too_many_points" and "pass_through" in error.detail


@pytest.mark.parametrize("times, detail", [([601.0], "times[0]: 601 s"),
                                           ([1.0, 1.0 + 1e-12], "times[1]")])
def test_cartesian_times_are_bounded(times, detail):
    error = rejected(cartesian, [tip_goal()] * len(times), times)
    assert error.reason == ("too_long" if len(times) == 1 else "time_not_increasing")
    assert detail in error.detail


def test_a_cartesian_path_longer_than_max_duration_is_refused_before_it_is_sampled():
    """0.1 m at 1e-6 m/s from the limits: 1e5 s, 1e7 samples at 100 Hz; refused before any."""
    error = rejected(cartesian, [tip_goal()], max_linear_velocity=1e-6)
    assert error.reason == "too_long" and "max_duration 600 s" in error.detail
    lasts = float(error.detail.split("lasts ")[1].split(" s")[0])
    assert lasts >= 0.1 / 1e-6


def test_the_brake_before_a_line_counts_toward_max_duration():
    """From a motion under way: a brake of b s, then the line of d s; max_duration d + b / 2
    holds the line alone, not both."""
    motion, start = moving()
    joined = cartesian([tip_goal()], motion=motion, start=start)
    brake, line = (joined.parts[k].trajectory.duration for k in (0, -1))
    assert brake == pytest.approx(max(np.abs(motion.sample(start)[1]) / LIMITS.acceleration))
    assert joined.end - start == pytest.approx(brake + line)
    error = rejected(cartesian, [tip_goal()], motion=motion, start=start,
                     max_duration=line + brake / 2)
    assert error.reason == "too_long"


@pytest.mark.parametrize("times", [None, [4.0]])
def test_a_pose_a_thousand_kilometres_away_is_unreachable(times):
    error = rejected(cartesian, [((1e6, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))], times)
    assert error.reason == "unreachable" and "1e+06 m from joint panda_joint1" in error.detail


def test_the_reach_holds_every_configuration():
    """The ball of the reach check holds the tip for 2000 random configurations within the
    limits (forward kinematics here), and is not loose by more than the arm's offsets: some
    reach 80 % of it."""
    position = tip_pose(ROBOT, HOME)[0]
    error = rejected(cartesian, [(position + [0.0, 0.0, 1.0], (1.0, 0.0, 0.0, 0.0))])
    radius = float(error.detail.split("reaches (")[1].split(" m")[0])
    model = ROBOT.model
    data = model.createData()
    tip = model.getFrameId(ROBOT.tip_frame)
    rng = np.random.default_rng(3)
    distances = []
    for q in rng.uniform(ROBOT.lower, ROBOT.upper, (2000, J)):
        pinocchio.framesForwardKinematics(model, data, ROBOT.configuration(q))
        distances.append(np.linalg.norm(data.oMf[tip].translation - data.oMi[1].translation))
    assert max(distances) <= radius * (1 + 1e-3)  # the detail rounds to 4 digits
    assert max(distances) >= 0.8 * radius


def test_cartesian_work_is_linear_in_the_poses():
    """The issue's goal, poses 1 ms apart (10 um each), 300 and 3000 of them: the memory it takes
    grows with their number (~10x), not with its square (it was ~75x: 2.9 MiB, then 214)."""
    peaks = []
    for count in (300, 3000):
        poses = [tip_goal((1e-5 * i, 0.0, 0.0)) for i in range(1, count + 1)]
        tracemalloc.start()
        try:
            cartesian(poses, list(np.arange(1, count + 1) * 1e-3))
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    assert peaks[1] < 15 * peaks[0], [p / 2 ** 20 for p in peaks]


def test_stretching_that_does_not_converge_is_a_limit_not_internal(monkeypatch):
    """The joint-limit stretch is tried _MAX_STRETCHES times; if the limits still do not hold
    (the samples move with the stretch, so finite differences of the IK need not shrink as
    1/k), the answer is the limit, named, not `internal`. One try forces it here: 0.2 m in
    0.2 s, within Cartesian limits of 10 m/s and 100 m/s^2, not within the joints'."""
    monkeypatch.setattr(cartesian_module, "_MAX_STRETCHES", 1)
    error = rejected(cartesian, [tip_goal((0.2, 0.0, 0.0))], [0.2], max_linear_velocity=10.0,
                     max_linear_acceleration=100.0)
    assert error.reason in ("velocity_limit", "acceleration_limit")
    assert "still, after stretching time 1x in 1 tries" in error.detail


def hostile_number():
    return st.one_of(st.floats(-0.15, 0.15), st.sampled_from(EDGES))


@st.composite
def cartesian_goals(draw):
    """Poses near the tip's home pose, then some made hostile: edge coordinates, quaternions
    that are not unit, far away; times rising, or edge values."""
    count = draw(st.integers(1, 3))
    position, quaternion = tip_pose(ROBOT, HOME)
    poses = [(position + [draw(st.floats(-0.15, 0.15)) for _ in range(3)], quaternion.copy())
             for _ in range(count)]
    for _ in range(draw(st.integers(0, 2))):
        i = draw(st.integers(0, count - 1))
        kind = draw(st.sampled_from(["position", "quaternion", "far", "length"]))
        p, q = poses[i]
        if kind == "position":
            p = list(p)
            p[draw(st.integers(0, 2)) % max(len(p), 1):] = [draw(st.sampled_from(EDGES))]
        elif kind == "quaternion":
            q = np.array([draw(st.sampled_from(EDGES + [0.5, 1.0])) for _ in range(4)])
        elif kind == "far" and len(p) == 3:
            p = np.asarray(p) + draw(st.sampled_from([1.0, 2.0, 1e3, 1e30]))
        else:
            p = list(p)[:draw(st.integers(0, 2))]
        poses[i] = (p, q)
    times = None
    if draw(st.booleans()):
        times = list(np.cumsum([draw(st.one_of(st.floats(0.3, 3.0), st.sampled_from(
            STEP_EDGES))) for _ in range(count)]))
    return poses, times


@hypothesis_settings(max_examples=120, deadline=None, derandomize=True,
                     suppress_health_check=[HealthCheck.too_slow])
@given(goal=cartesian_goals(), method=st.sampled_from(METHODS), on_limit=st.sampled_from(
    ["scale", "reject"]), pass_through=st.booleans(), max_duration=st.sampled_from([5.0, 600.0]),
    start_moving=st.booleans())
def test_every_cartesian_goal_is_planned_within_the_limits_or_rejected_with_a_reason(
        goal, method, on_limit, pass_through, max_duration, start_moving):
    poses, times = goal
    motion, start = moving() if start_moving else (at_rest(), 0.0)
    result = planned_or_rejected(cartesian, poses, times, motion, start, interpolator=method,
                                 on_limit=on_limit, pass_through=pass_through,
                                 max_duration=max_duration)
    if result is not None:
        assert result.end - start <= max_duration
        line = result.parts[-1].trajectory
        assert np.all(line.positions >= LIMITS.lower) and np.all(line.positions <= LIMITS.upper)
        assert np.all(np.abs(line.velocities) <= LIMITS.velocity * (1 + 1e-9))
