"""The jerk_limited interpolator (issue 12): durations against closed forms and against ruckig
called here directly, the limits (velocity, acceleration, and jerk by finite differences at
1 kHz) at every sample, continuity at the knots, given times, input checks, and the jerk-limited
brake."""

import math

import numpy as np
import pytest
import ruckig

from trajectory_server.errors import REASONS, TrajectoryError
from trajectory_server.interpolation import plan
from trajectory_server.jerk import brake, rest_to_rest_duration

DT = 1e-3  # the node's fastest setpoint period, s


def jerk_plan(positions, times=None, **kwargs):
    return plan(positions, times, method="jerk_limited", **kwargs)


def ruckig_duration(start, target, v_max, a_max, j_max, synchronize=True, minimum=None):
    """Ruckig's own time-optimal duration (and its per-joint durations) of one segment:
    start and target (positions, velocities, accelerations), each (J,)."""
    joints = len(v_max)
    inp = ruckig.InputParameter(joints)
    inp.current_position, inp.current_velocity, inp.current_acceleration = \
        (np.asarray(x, dtype=float).tolist() for x in start)
    inp.target_position, inp.target_velocity, inp.target_acceleration = \
        (np.asarray(x, dtype=float).tolist() for x in target)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = \
        (np.asarray(x, dtype=float).tolist() for x in (v_max, a_max, j_max))
    inp.synchronization = ruckig.Synchronization.Time if synchronize else \
        ruckig.Synchronization.No
    inp.minimum_duration = minimum
    trajectory = ruckig.Trajectory(joints)
    ruckig.Ruckig(joints).calculate(inp, trajectory)
    return trajectory.duration, np.array(trajectory.independent_min_durations)


def safe_state(rng, v_max, a_max, j_max, share=0.9):
    """A random (v, a) within the limits from which the limits can hold: |a| <= share a_max and
    v such that v + a|a| / (2 j_max) stays within +-v_max (the velocity it reaches first)."""
    a = rng.uniform(-share, share, len(v_max)) * np.minimum(a_max, np.sqrt(j_max * v_max))
    drift = a * np.abs(a) / (2 * j_max)
    low, high = np.maximum(-v_max, -v_max - drift), np.minimum(v_max, v_max - drift)
    return low + rng.uniform(0.05, 0.95, len(v_max)) * (high - low), a


def check_limits(traj, v_max, a_max, j_max, rest_at_end=True):
    """Sampled at 1 kHz from 0 to past the end: |v|, |a| within the limits, |jerk| from finite
    differences of the accelerations and of the positions (third differences) within 1 %."""
    end = traj.duration + (0.05 if rest_at_end else 0.0)
    t = np.arange(0.0, end, DT)
    q, qd, qdd = traj.sample(t)
    assert np.all(np.abs(qd) <= v_max * (1 + 1e-9)), np.abs(qd).max(axis=0) / v_max
    assert np.all(np.abs(qdd) <= a_max * (1 + 1e-9)), np.abs(qdd).max(axis=0) / a_max
    from_accelerations = np.abs(np.diff(qdd, axis=0)) / DT
    assert np.all(from_accelerations <= j_max * 1.01), (from_accelerations.max(axis=0) / j_max)
    from_positions = np.abs(np.diff(q, n=3, axis=0)) / DT ** 3
    assert np.all(from_positions <= j_max * 1.01 + 1e-4), (from_positions.max(axis=0) / j_max)
    return t, q, qd, qdd


# --- durations: closed forms ----------------------------------------------------------------

# Rest to rest over d with limits v, a, j the profile is symmetric: it accelerates to a peak
# velocity v_p and brakes back. Reaching v_p from rest takes t_1 = a/j + v_p/a with a phase at a
# (when v_p > a^2/j), else t_1 = 2 sqrt(v_p/j); and accelerating and braking cover d = v_p t_1.
CASES = {
    # neither a nor v reached: d = v_p 2 sqrt(v_p/j) -> T = 2 t_1 = 2 (4 d / j)^(1/3)
    "jerk only": (0.01, 1.0, 2.0, 10.0, lambda d, v, a, j: 2 * (4 * d / j) ** (1 / 3)),
    # a reached, v not: v_p^2 / a + v_p a / j - d = 0, T = 2 (a/j + v_p/a)
    "acceleration": (0.5, 2.0, 1.0, 10.0, lambda d, v, a, j: 2 * (
        a / j + (a / 2) * (math.sqrt((a / j) ** 2 + 4 * d / a) - a / j) / a)),
    # a and v reached, the full 7 phases: cruise at v for (d - v t_1) / v, T = d/v + v/a + a/j
    "seven phases": (3.0, 1.0, 2.0, 10.0, lambda d, v, a, j: d / v + v / a + a / j),
    # v reached before a (v < a^2/j): T = d / v + 2 sqrt(v/j)
    "velocity, not acceleration": (1.0, 0.2, 2.0, 10.0,
                                   lambda d, v, a, j: d / v + 2 * math.sqrt(v / j)),
}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rest_to_rest_duration_is_the_closed_form(case, sign):
    d, v, a, j, closed_form = CASES[case]
    expected = closed_form(d, v, a, j)
    traj = jerk_plan([[0.3], [0.3 + sign * d]], max_velocity=v, max_acceleration=a, max_jerk=j)
    assert traj.duration == pytest.approx(expected, rel=1e-9)
    assert rest_to_rest_duration(d, v, a, j) == pytest.approx(expected, rel=1e-12)
    reference, _ = ruckig_duration(([0.3], [0], [0]), ([0.3 + sign * d], [0], [0]), [v], [a], [j])
    assert traj.duration == pytest.approx(reference, rel=1e-12)
    # Which limits the profile reaches is the case's: the peaks say so.
    reaches_a = traj.peak_acceleration[0] == pytest.approx(a, rel=1e-9)
    reaches_v = traj.peak_velocity[0] == pytest.approx(v, rel=1e-9)
    assert (reaches_a, reaches_v) == {"jerk only": (False, False), "acceleration": (True, False),
                                      "seven phases": (True, True),
                                      "velocity, not acceleration": (False, True)}[case]
    check_limits(traj, v, a, j)


def test_from_full_speed_toward_a_far_target_it_only_brakes():
    # Cruising at v_max with a = 0 toward a target: cruise, then brake as a rest-to-rest profile
    # brakes, half of its 2 t_1: T = (d - v t_1 / 2) / v + t_1 = d / v + t_1 / 2.
    v, a, j, d = 1.0, 2.0, 10.0, 3.0
    t_1 = a / j + v / a
    traj = jerk_plan([[0.0], [d]], max_velocity=v, max_acceleration=a, max_jerk=j,
                     start_velocity=[v])
    assert traj.duration == pytest.approx(d / v + t_1 / 2, rel=1e-9)
    _, qd, _ = traj.sample(np.linspace(0, traj.duration, 2001))
    assert np.all(np.diff(qd[:, 0]) <= 1e-12)  # never faster, no reversal


# --- durations: ruckig, seeded random states ------------------------------------------------

@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("moving", [False, True])
@pytest.mark.parametrize("synchronize", [True, False])
def test_duration_is_ruckigs_time_optimum(seed, moving, synchronize):
    rng = np.random.default_rng(seed)
    joints = int(rng.integers(1, 8))
    v_max, a_max = rng.uniform(0.3, 3.0, joints), rng.uniform(1.0, 20.0, joints)
    j_max = rng.uniform(10.0, 8000.0, joints)
    q = rng.uniform(-2.0, 2.0, (2, joints))
    v0, a0 = safe_state(rng, v_max, a_max, j_max) if moving else (np.zeros(joints),) * 2
    traj = jerk_plan(q, max_velocity=v_max, max_acceleration=a_max, max_jerk=j_max,
                     start_velocity=v0, start_acceleration=a0, synchronize=synchronize)
    duration, each = ruckig_duration((q[0], v0, a0), (q[1], 0 * v0, 0 * a0), v_max, a_max, j_max,
                                     synchronize)
    assert traj.duration == pytest.approx(duration, rel=1e-6)
    if synchronize:
        np.testing.assert_array_equal(traj.knot_times[-1], traj.duration)  # all end together
    else:
        np.testing.assert_allclose(traj.knot_times[-1], each, rtol=1e-6)  # each its own
    start = traj.sample([0.0])
    np.testing.assert_allclose([x[0] for x in start], [q[0], v0, a0], rtol=0, atol=1e-12)
    end = traj.sample(traj.knot_times[-1])
    np.testing.assert_allclose(np.diagonal(end[0]), q[1], rtol=0, atol=1e-9)
    check_limits(traj, v_max, a_max, j_max)


# --- several waypoints ----------------------------------------------------------------------

def knots_and_limits(seed, n=6, joints=3):
    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(scale=0.6, size=(n, joints)), axis=0)
    limits = dict(max_velocity=rng.uniform(0.5, 2.0, joints),
                  max_acceleration=rng.uniform(1.0, 10.0, joints),
                  max_jerk=rng.uniform(10.0, 200.0, joints))
    return rng, q, limits


def lecture_via_velocities(q, h):
    """The lecture's heuristic, written out: 0 where the slopes change sign (or one is 0),
    else their mean."""
    out = np.zeros((len(q) - 2, q.shape[1]))
    for i in range(1, len(q) - 1):
        for k in range(q.shape[1]):
            before = (q[i, k] - q[i - 1, k]) / h[i - 1]
            after = (q[i + 1, k] - q[i, k]) / h[i]
            out[i - 1, k] = (before + after) / 2 if before * after > 0 else 0.0
    return out


def test_with_zero_via_velocities_each_segment_is_the_rest_to_rest_optimum():
    _, q, limits = knots_and_limits(1, joints=1)
    traj = jerk_plan(q, via_velocities="zero", **limits)
    v, a, j = (float(limits[k][0]) for k in ("max_velocity", "max_acceleration", "max_jerk"))
    expected = [rest_to_rest_reference(abs(d), v, a, j) for d in np.diff(q[:, 0])]
    np.testing.assert_allclose(np.diff(traj.knot_times[:, 0]), expected, rtol=1e-9)
    _, qd, qdd = traj.sample(traj.knot_times[:, 0])
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)


@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("synchronize", [True, False])
def test_knots_at_rest_plan_as_with_their_zero_states_given(n, synchronize):
    """At rest at every knot (2 knots, or via velocities 0), plan takes the states as rows of 0
    without arrays of them: the same plan, bit for bit, as with those zeros given."""
    _, q, limits = knots_and_limits(n, n=n)
    zeros = np.zeros(q.shape)
    at_rest = jerk_plan(q, via_velocities="zero", synchronize=synchronize, **limits)
    given = jerk_plan(q, velocities=zeros, accelerations=zeros, synchronize=synchronize,
                      **limits)
    np.testing.assert_array_equal(at_rest.knot_times, given.knot_times)
    t = np.linspace(-0.1, given.duration + 0.1, 301)
    np.testing.assert_array_equal(np.stack(at_rest.sample(t)), np.stack(given.sample(t)))


def rest_to_rest_reference(d, v, a, j):
    """The closed forms of CASES, picked by which limits the profile reaches."""
    if v <= a * a / j:  # a is never reached before v
        return d / v + 2 * math.sqrt(v / j) if d >= 2 * v * math.sqrt(v / j) else \
            CASES["jerk only"][4](d, v, a, j)
    if d >= v * (a / j + v / a):
        return CASES["seven phases"][4](d, v, a, j)
    return CASES["acceleration"][4](d, v, a, j) if d > 2 * a ** 3 / j ** 2 else \
        CASES["jerk only"][4](d, v, a, j)


@pytest.mark.parametrize("synchronize", [True, False])
def test_heuristic_via_velocities_from_the_rest_to_rest_times(synchronize):
    _, q, limits = knots_and_limits(2)
    traj = jerk_plan(q, synchronize=synchronize, **limits)
    h = np.array([[rest_to_rest_reference(abs(d), *(float(limits[n][k]) for n in (
        "max_velocity", "max_acceleration", "max_jerk"))) for k, d in enumerate(row)]
        for row in np.diff(q, axis=0)])
    if synchronize:
        h = np.repeat(h.max(axis=1, keepdims=True), q.shape[1], axis=1)
    expected = np.column_stack([lecture_via_velocities(q[:, [k]], h[:, k])[:, 0]
                                for k in range(q.shape[1])])
    times = traj.knot_times[1:-1]
    qd = np.array([traj.sample([times[i, k]])[1][0, k] for i in range(len(times))
                   for k in range(q.shape[1])]).reshape(expected.shape)
    np.testing.assert_allclose(qd, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("variant", ["heuristic", "zero", "given", "moving", "unsynchronized"])
def test_waypoints_continuous_at_the_knots_and_within_the_limits(seed, variant):
    rng, q, limits = knots_and_limits(seed)
    kwargs = dict(limits)
    v_max, a_max, j_max = (limits[k] for k in ("max_velocity", "max_acceleration", "max_jerk"))
    if variant == "zero":
        kwargs["via_velocities"] = "zero"
    elif variant == "given":
        velocities = rng.uniform(-0.5, 0.5, q.shape) * v_max
        velocities[-1] = 0.0
        kwargs["velocities"] = velocities
    elif variant == "moving":
        kwargs["start_velocity"], kwargs["start_acceleration"] = safe_state(rng, v_max, a_max,
                                                                            j_max)
    elif variant == "unsynchronized":
        kwargs["synchronize"] = False
    traj = jerk_plan(q, **kwargs)
    check_limits(traj, v_max, a_max, j_max)
    for k in range(q.shape[1]):
        knots = traj.knot_times[:, k]
        np.testing.assert_allclose(traj.sample(knots)[0][:, k], q[:, k], rtol=0, atol=1e-8)
        if variant == "given":
            np.testing.assert_allclose(traj.sample(knots)[1][:, k], velocities[:, k], atol=1e-9)
        before, after = traj.sample(knots[1:-1] - 1e-9), traj.sample(knots[1:-1] + 1e-9)
        for order, tolerance in enumerate((1e-8, 1e-7, 1e-6)):
            np.testing.assert_allclose(before[order][:, k], after[order][:, k], rtol=0,
                                       atol=tolerance)


def test_preempting_a_running_plan_keeps_the_stream_continuous():
    _, q, limits = knots_and_limits(5)
    first = jerk_plan(q[:3], **limits)
    t_switch = 0.6 * first.duration
    state = [x[0] for x in first.sample([t_switch])]
    second = jerk_plan(np.vstack([state[0], q[3:]]), start_velocity=state[1],
                       start_acceleration=state[2], **limits)
    t = np.arange(0.0, t_switch + second.duration, DT)
    before = t < t_switch
    stream = [np.where(before[:, None], a, b) for a, b in zip(
        first.sample(t), second.sample(t - t_switch))]
    v_max, a_max, j_max = (limits[k] for k in ("max_velocity", "max_acceleration", "max_jerk"))
    assert np.all(np.abs(np.diff(stream[2], axis=0)) / DT <= j_max * 1.01)
    assert np.all(np.abs(stream[1]) <= v_max * (1 + 1e-9))
    assert np.all(np.abs(stream[2]) <= a_max * (1 + 1e-9))
    np.testing.assert_allclose(np.diff(stream[0], axis=0) / DT, stream[1][:-1], atol=0.05)


# --- given times ----------------------------------------------------------------------------

def test_given_times_that_the_limits_allow_are_met_exactly():
    _, q, limits = knots_and_limits(3)
    slow = jerk_plan(q, **limits)
    times = slow.knot_times[:, 0] * 1.3
    traj = jerk_plan(q, times, **limits)
    np.testing.assert_allclose(traj.knot_times, np.repeat(times[:, None], q.shape[1], axis=1),
                               rtol=1e-12)
    assert traj.time_scale == 1.0
    check_limits(traj, *(limits[k] for k in ("max_velocity", "max_acceleration", "max_jerk")))


@pytest.mark.parametrize("synchronize", [True, False])
def test_given_times_too_short_stretch_to_the_minimum_or_are_rejected(synchronize):
    q = np.array([[0.0, 0.0], [1.0, 0.05]])
    limits = dict(max_velocity=[1.0, 1.0], max_acceleration=[2.0, 2.0], max_jerk=[10.0, 10.0])
    shortest, each = ruckig_duration((q[0], [0, 0], [0, 0]), (q[1], [0, 0], [0, 0]),
                                     *limits.values())
    traj = jerk_plan(q, [0.0, 1.0], synchronize=synchronize, **limits)
    assert traj.time_scale == pytest.approx(shortest / 1.0, rel=1e-12)
    if synchronize:
        assert traj.duration == pytest.approx(shortest, rel=1e-12)
    else:  # joint 1 can make the 1 s, joint 0 takes its own shortest time
        np.testing.assert_allclose(traj.knot_times[-1], [each[0], 1.0], rtol=1e-12)
    check_limits(traj, *(np.array(v) for v in limits.values()))
    with pytest.raises(TrajectoryError) as error:
        jerk_plan(q, [0.0, 1.0], on_limit="reject", synchronize=synchronize, **limits)
    assert error.value.reason == "velocity_limit" and error.value.joint == 0
    assert error.value.limit == pytest.approx(shortest) and error.value.value == 1.0


@pytest.mark.parametrize("distance, reason", [(3.0, "velocity_limit"),
                                              (0.5, "acceleration_limit"),
                                              (0.01, "jerk_limit")])
def test_rejection_names_the_limit_that_binds(distance, reason):
    # The cases of CASES: which limit the time-optimal profile reaches is the one that binds.
    limits = dict(max_velocity=1.0, max_acceleration=1.0, max_jerk=10.0)
    shortest = jerk_plan([[0.0], [distance]], **limits).duration
    with pytest.raises(TrajectoryError) as error:
        jerk_plan([[0.0], [distance]], [0.0, 0.9 * shortest], on_limit="reject", **limits)
    assert error.value.reason == reason and reason in REASONS
    assert error.value.field == "times" and error.value.index == 1
    jerk_plan([[0.0], [distance]], [0.0, shortest * (1 + 1e-9)], on_limit="reject", **limits)


# --- input checks ---------------------------------------------------------------------------

LIMITS = dict(max_velocity=1.0, max_acceleration=2.0, max_jerk=10.0)


def rejected(positions=((0.0, 0.0), (1.0, 0.5)), times=None, **kwargs):
    arguments = dict(LIMITS)
    arguments.update(kwargs)
    with pytest.raises(TrajectoryError) as error:
        jerk_plan(np.array(positions, dtype=float), times, **arguments)
    assert error.value.reason in REASONS
    return error.value


@pytest.mark.parametrize("field", ["max_velocity", "max_acceleration", "max_jerk"])
def test_every_limit_is_needed(field):
    for missing in (None, np.inf, [1.0, np.inf]):
        assert rejected(**{field: missing}).reason == "missing_limit"
    for bad in (0.0, -1.0, np.nan):
        error = rejected(**{field: bad})
        assert error.field == field and error.reason == "invalid_input"


@pytest.mark.parametrize("velocity, acceleration", [
    ([1.5, 0.0], [0.0, 0.0]),    # faster than max_velocity
    ([0.0, 0.0], [0.0, -2.5]),   # more acceleration than max_acceleration
    ([0.9, 0.0], [1.5, 0.0]),    # within both, but v + a^2 / (2 j) = 1.0125 passes v_max
])
def test_a_start_state_beyond_the_limits_is_refused(velocity, acceleration):
    error = rejected(start_velocity=velocity, start_acceleration=acceleration)
    assert error.reason == "start_state" and error.joint == int(np.argmax(
        np.abs(velocity) + np.abs(acceleration)))


def test_knot_states_beyond_the_limits_are_refused():
    q = [[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]]
    velocities = np.zeros((3, 2))
    velocities[1, 1] = 1.2
    error = rejected(q, velocities=velocities)
    assert (error.reason, error.field, error.index, error.joint) == ("velocity_limit",
                                                                      "velocities", 1, 1)
    accelerations = np.zeros((3, 2))
    accelerations[1, 0] = 2.5
    error = rejected(q, accelerations=accelerations)
    assert (error.reason, error.field, error.index, error.joint) == ("acceleration_limit",
                                                                      "accelerations", 1, 0)


@pytest.mark.parametrize("kwargs, reason", [
    (dict(positions=[[0.0], [1e30]]), "too_long"),
    (dict(positions=[[0.0], [1e5]]), "too_long"),
    (dict(positions=[[0.0], [1.0]], times=[0.0, 1e4]), "too_long"),
    (dict(max_velocity=1e30, max_acceleration=1e30, max_jerk=1e30), "no_profile"),
    (dict(max_velocity=1e308, max_acceleration=1e308, max_jerk=1e308), "no_profile"),
    (dict(max_velocity=1e-300, max_acceleration=1e-300, max_jerk=1e-300), None),
])
def test_extreme_input_gets_an_answer_not_a_crash(kwargs, reason):
    error = rejected(**kwargs)
    assert reason is None or error.reason == reason, error


def test_a_goal_where_nothing_moves():
    traj = jerk_plan([[0.2, 0.3], [0.2, 0.3], [0.5, 0.3]], **LIMITS)
    assert traj.knot_times[1, 0] == pytest.approx(1e-3)  # MIN_SEGMENT_DURATION, at rest
    np.testing.assert_array_equal(traj.sample([5e-4])[0][0], [0.2, 0.3])


def ruckig_samples(inp, t):
    """Ruckig's own at_time at times t: positions, velocities, accelerations, each (K, J)."""
    trajectory = ruckig.Trajectory(inp.degrees_of_freedom)
    ruckig.Ruckig(inp.degrees_of_freedom).calculate(inp, trajectory)
    return [np.array(x) for x in zip(*(trajectory.at_time(time) for time in t))]


@pytest.mark.parametrize("seed", range(4))
def test_samples_are_ruckigs_own(seed):
    # The pieces read from ruckig's profiles give what its at_time gives, brake phases included
    # (the brake from beyond max_acceleration, which the velocity interface starts with).
    rng = np.random.default_rng(seed)
    joints = 3
    v_max, a_max = rng.uniform(0.5, 2.0, joints), rng.uniform(1.0, 10.0, joints)
    j_max = rng.uniform(10.0, 500.0, joints)
    q = rng.uniform(-1, 1, (2, joints))
    v0, a0 = safe_state(rng, v_max, a_max, j_max)
    traj = jerk_plan(q, max_velocity=v_max, max_acceleration=a_max, max_jerk=j_max,
                     start_velocity=v0, start_acceleration=a0)
    inp = ruckig.InputParameter(joints)
    inp.current_position, inp.current_velocity, inp.current_acceleration = \
        q[0].tolist(), v0.tolist(), a0.tolist()
    inp.target_position = q[1].tolist()
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = \
        v_max.tolist(), a_max.tolist(), j_max.tolist()
    t = np.linspace(0.0, traj.duration * (1 - 1e-9), 777)
    for ours, theirs in zip(traj.sample(t), ruckig_samples(inp, t)):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)

    a_beyond = 1.5 * a_max * np.sign(rng.uniform(-1, 1, joints))
    stop = brake(q[0], v0, a_beyond, a_max, j_max)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.synchronization = ruckig.Synchronization.No
    inp.current_acceleration = a_beyond.tolist()
    inp.target_velocity = [0.0] * joints
    t = np.linspace(0.0, stop.knot_times[-1].min() * (1 - 1e-9), 555)
    for ours, theirs in zip(stop.sample(t), ruckig_samples(inp, t)):
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)
    assert np.abs(np.diff(stop.sample(np.arange(0, stop.duration, DT))[2], axis=0)).max() <= \
        j_max.max() * DT * 1.01


# --- the jerk-limited brake -----------------------------------------------------------------

@pytest.mark.parametrize("v0, a_max, j_max, expected", [
    (1.0, 2.0, 10.0, 1.0 / 2.0 + 2.0 / 10.0),      # v0 >= a^2/j: T = v0/a + a/j
    (0.1, 2.0, 10.0, 2 * math.sqrt(0.1 / 10.0)),   # v0 < a^2/j: T = 2 sqrt(v0/j)
    (-1.0, 2.0, 10.0, 1.0 / 2.0 + 2.0 / 10.0),
])
def test_brake_from_cruising_takes_the_closed_form_time(v0, a_max, j_max, expected):
    traj = brake([0.5], [v0], [0.0], a_max, j_max)
    assert traj.duration == pytest.approx(expected, rel=1e-9)
    q, qd, qdd = traj.sample([traj.duration, traj.duration + 1.0])
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd[0], 0.0, atol=1e-12)
    np.testing.assert_array_equal(q[1], traj.knot_positions[-1])
    check_limits(traj, np.inf, a_max, j_max)


@pytest.mark.parametrize("seed", range(6))
def test_brake_from_any_state_is_ruckigs_and_keeps_acceleration_and_jerk(seed):
    rng = np.random.default_rng(seed)
    joints = 4
    a_max, j_max = rng.uniform(1.0, 20.0, joints), rng.uniform(10.0, 8000.0, joints)
    v0, a0 = rng.uniform(-2, 2, joints), rng.uniform(-1, 1, joints) * a_max
    q0 = rng.uniform(-1, 1, joints)
    traj = brake(q0, v0, a0, a_max, j_max)
    inp = ruckig.InputParameter(joints)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.synchronization = ruckig.Synchronization.No
    inp.current_position, inp.current_velocity, inp.current_acceleration = \
        q0.tolist(), v0.tolist(), a0.tolist()
    inp.max_acceleration, inp.max_jerk = a_max.tolist(), j_max.tolist()
    reference = ruckig.Trajectory(joints)
    ruckig.Ruckig(joints).calculate(inp, reference)
    np.testing.assert_allclose(traj.knot_times[-1], reference.independent_min_durations,
                               rtol=1e-12)
    np.testing.assert_allclose(traj.knot_positions[-1], reference.at_time(reference.duration)[0],
                               rtol=0, atol=1e-9)
    start = traj.sample([0.0])
    np.testing.assert_allclose([x[0] for x in start], [q0, v0, a0], atol=1e-12)
    check_limits(traj, np.inf, a_max, j_max)


def test_brake_needs_finite_limits_and_finite_states():
    for kwargs in (dict(max_jerk=np.inf), dict(max_acceleration=None), dict(velocity=[np.nan])):
        arguments = dict(position=[0.0], velocity=[1.0], acceleration=[0.0],
                         max_acceleration=2.0, max_jerk=10.0)
        arguments.update(kwargs)
        with pytest.raises(TrajectoryError) as error:
            brake(**arguments)
        assert error.value.reason in REASONS
