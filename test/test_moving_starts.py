"""Goals timed from the limits that start from a moving state (the node's preemption path,
issue 12 item 2): monotone wherever a monotone motion of the family exists (no reversal, no
pass beyond the target), within 10 % of the family's fastest such profile, within the limits
and continuous with the start state; states that must reverse or overshoot brake first.

The references are the test's own: the trapezoid from a velocity in closed form (LSPB, and a
lower bound for every family), and for the polynomials the shortest duration whose segment,
made by solving its boundary conditions, keeps the limits and its velocity's sign on dense
samples, found by a scan and a bisection over T. scipy's Hermite, spline and Bernstein
polynomials check that the plans are the family's segments.
"""

import numpy as np
import pytest
from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

from trajectory_server.errors import REASONS
from trajectory_server.interpolation import (MIN_SEGMENT_DURATION, TrajectoryError, plan,
                                             stop)
from trajectory_server.limits import Limits
from trajectory_server.motion import JointGoal, Motion, Settings, plan_joint_goal

POLYNOMIALS = {"cubic": 3, "spline": 3, "quintic": 5}
METHODS = ("lspb",) + tuple(POLYNOMIALS)
ACCELERATION_STARTS = ("quintic", "jerk_limited")
CONFIGS = [(1, True), (7, True), (7, False)]  # joints, synchronize
STATES = 12  # seeded states per method and configuration
SAMPLES = 4001


def trapezoid_time(d, u, v_max, a_max):
    """The fastest time (s) over d > 0 rad from speed 0 <= u <= v_max toward the target, to
    rest there, with |v| <= v_max and |a| <= a_max, by cases: the triangle (speed up to
    sqrt(a d + u^2/2), brake), else speed up to v_max, cruise, brake. NaN if it cannot stop."""
    if u * u > 2 * a_max * d * (1 + 1e-12):
        return np.nan
    peak = np.sqrt(a_max * d + 0.5 * u * u)
    if peak <= v_max:
        return (peak - u) / a_max + peak / a_max
    speed_up, brake = (v_max ** 2 - u ** 2) / (2 * a_max), v_max ** 2 / (2 * a_max)
    return (v_max - u) / a_max + (d - speed_up - brake) / v_max + v_max / a_max


def segment_coefficients(degree, d, u, w, durations):
    """(K, degree + 1) ascending coefficients in t of the segment from (0, u, w) to (d, 0, 0)
    at each of durations (K,): the boundary conditions (position and velocity; quintic also
    acceleration) at t = 0 and t = T, solved as linear systems."""
    n, durations = degree + 1, np.asarray(durations, dtype=float)
    orders = (0, 1) if degree == 3 else (0, 1, 2)
    k = np.arange(n)

    def rows(t, order):
        factor = np.array([np.prod(np.arange(i - order + 1, i + 1)) if i >= order else 0.0
                           for i in k])
        return factor * np.where(k >= order, t[..., None] ** np.maximum(k - order, 0), 0.0)

    matrix = np.stack([rows(np.zeros_like(durations), r) for r in orders]
                      + [rows(durations, r) for r in orders], axis=1)
    rhs = np.array([0.0, u, w][:len(orders)] + [d, 0.0, 0.0][:len(orders)])
    return np.linalg.solve(matrix, np.broadcast_to(rhs, durations.shape + (n,))[..., None])[..., 0]


def segment_fits(degree, d, u, w, v_max, a_max, durations, samples):
    """Per duration (K,): does the segment keep |v| <= v_max, |a| <= a_max and v >= 0 on
    `samples` points (a relative 1e-9 allowed)? In x = t/T the segment is sum_k c_k T^k x^k."""
    durations = np.asarray(durations, dtype=float)
    unit = segment_coefficients(degree, d, u, w, durations) * \
        durations[:, None] ** np.arange(degree + 1)
    x, k = np.linspace(0.0, 1.0, samples), np.arange(degree + 1)[:, None]
    velocity = unit[:, 1:] @ (k[1:] * x ** (k[1:] - 1)) / durations[:, None]
    acceleration = unit[:, 2:] @ (k[2:] * (k[2:] - 1) * x ** (k[2:] - 2)) / \
        durations[:, None] ** 2
    return ((np.abs(velocity).max(axis=1) <= v_max * (1 + 1e-9))
            & (np.abs(acceleration).max(axis=1) <= a_max * (1 + 1e-9))
            & (velocity.min(axis=1) >= -1e-9 * v_max))


def best_polynomial_duration(degree, d, u, w, v_max, a_max):
    """The shortest common T (s) in which every joint's segment (arrays (J,)) fits
    (`segment_fits`), at least MIN_SEGMENT_DURATION, or NaN: a scan from below the trapezoids'
    time (no profile is faster) up to 30 times it in steps of 0.5 %, then a bisection."""
    floor = max(max(trapezoid_time(*x) for x in zip(d, u, v_max, a_max)),
                MIN_SEGMENT_DURATION)

    def all_fit(durations, samples=401):
        return np.all([segment_fits(degree, *x, durations, samples)
                       for x in zip(d, u, w, v_max, a_max)], axis=0)

    grid = floor * 1.005 ** np.arange(int(np.log(30) / np.log(1.005)))
    ok = all_fit(grid)
    if not ok.any():
        return np.nan
    i = int(np.argmax(ok))
    if i == 0:
        return grid[0]
    low, high = grid[i - 1], grid[i]
    for _ in range(30):
        middle = 0.5 * (low + high)
        low, high = (low, middle) if all_fit([middle], SAMPLES)[0] else (middle, high)
    return high


def moving_state(rng, joints, method, toward=True):
    """Knots (2, J), limits and a start state (v0, a0) within the limits, toward the target
    (able to stop before it) or away from it. Half the states move at independent random
    speeds, half at speeds of one common pace (so that synchronized joints can agree on a
    monotone time)."""
    v_max, a_max = rng.uniform(0.5, 3.0, joints), rng.uniform(2.0, 20.0, joints)
    q0 = rng.uniform(-1.0, 1.0, joints)
    dq = rng.uniform(0.05, 2.0, joints) * rng.choice([-1.0, 1.0], joints)
    can_stop = np.minimum(v_max, np.sqrt(2 * a_max * np.abs(dq)))
    if rng.random() < 0.5:
        speed = rng.uniform(0.0, 1.0, joints) * can_stop
        a0 = rng.uniform(-0.5, 0.5, joints) * a_max
    else:  # as a motion timed by one pace tau: speeds ~ d / tau, accelerations ~ d / tau^2
        tau = rng.uniform(0.5, 3.0)
        speed = np.minimum(rng.uniform(0.0, 2.5, joints) * np.abs(dq) / tau, can_stop)
        a0 = np.clip(rng.uniform(-2.0, 2.0, joints) * np.abs(dq) / tau ** 2, -a_max, a_max)
    sign = np.sign(dq) if toward else -np.sign(dq)
    a0 = sign * a0 if method in ACCELERATION_STARTS else np.zeros(joints)
    return np.stack([q0, q0 + dq]), v_max, a_max, sign * speed, a0


def planned(method, knots, v_max, a_max, v0, a0, synchronize=True, **extra):
    return plan(knots, None, method=method, max_velocity=v_max, max_acceleration=a_max,
                start_velocity=v0, synchronize=synchronize,
                start_acceleration=a0 if method in ACCELERATION_STARTS else None, **extra)


def assert_monotone_within_limits(traj, knots, v_max, a_max, v0, a0, method):
    """Dense samples: continuity with the start state, no reversal, no pass beyond the target,
    the limits, and the target reached."""
    t = np.linspace(0.0, traj.duration, SAMPLES)
    q, qd, qdd = traj.sample(t)
    np.testing.assert_allclose(q[0], knots[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd[0], v0, rtol=0, atol=1e-12)
    if method in ACCELERATION_STARTS:
        np.testing.assert_allclose(qdd[0], a0, rtol=0, atol=1e-9)
    sign = np.sign(knots[1] - knots[0])
    assert np.all(sign * qd >= -1e-9 * v_max), "the velocity reverses"
    assert np.all(sign * (q - knots[1]) <= 1e-9), "a joint passes its target"
    assert np.all(np.abs(qd) <= v_max * (1 + 1e-9))
    assert np.all(np.abs(qdd) <= a_max * (1 + 1e-9))
    np.testing.assert_allclose(q[-1], knots[1], rtol=0, atol=1e-9)


def arrival_times(traj, synchronize):
    return traj.knot_times[-1] if not synchronize else np.full(traj.knot_times.shape[1],
                                                               traj.duration)


@pytest.mark.parametrize("joints, synchronize", CONFIGS)
def test_lspb_from_a_moving_state_is_the_trapezoid_from_it(joints, synchronize):
    for seed in range(STATES):
        knots, v_max, a_max, v0, a0 = moving_state(np.random.default_rng(seed), joints, "lspb")
        traj = planned("lspb", knots, v_max, a_max, v0, a0, synchronize)
        assert_monotone_within_limits(traj, knots, v_max, a_max, v0, a0, "lspb")
        sign = np.sign(knots[1] - knots[0])
        best = np.array([trapezoid_time(abs(d), s * v, vm, am) for d, s, v, vm, am in
                         zip(knots[1] - knots[0], sign, v0, v_max, a_max)])
        fastest = best if not synchronize else np.full(joints, best.max())
        np.testing.assert_allclose(arrival_times(traj, synchronize), fastest, rtol=1e-9)


@pytest.mark.parametrize("method", POLYNOMIALS)
@pytest.mark.parametrize("joints, synchronize", CONFIGS)
def test_polynomials_from_a_moving_state_are_monotone_and_near_their_fastest(
        method, joints, synchronize):
    degree, planned_states = POLYNOMIALS[method], 0
    for seed in range(STATES):
        knots, v_max, a_max, v0, a0 = moving_state(np.random.default_rng(seed), joints, method)
        sign = np.sign(knots[1] - knots[0])
        d, u, w = np.abs(knots[1] - knots[0]), sign * v0, sign * a0
        groups = [np.arange(joints)] if synchronize else [[k] for k in range(joints)]
        best = np.full(joints, np.nan)
        for g in groups:
            best[g] = best_polynomial_duration(degree, d[g], u[g], w[g], v_max[g], a_max[g])
        try:
            traj = planned(method, knots, v_max, a_max, v0, a0, synchronize)
        except TrajectoryError as error:  # no monotone profile: brake first
            assert error.reason == "start_state"
            assert np.isnan(best).any(), f"seed {seed}: refused, but {best} fits"
            continue
        planned_states += 1
        assert_monotone_within_limits(traj, knots, v_max, a_max, v0, a0, method)
        ratio = arrival_times(traj, synchronize) / best
        assert np.all(ratio <= 1.10) and np.all(ratio >= 1 - 1e-3), (seed, ratio)
    assert planned_states >= 2  # some states plan (seven synchronized joints: few)


@pytest.mark.parametrize("method", ("cubic", "spline", "quintic"))
def test_the_plan_is_the_familys_segment(method):
    """The plan from a moving state is the peer library's polynomial through the same end
    values in the plan's own time: scipy's Hermite cubic, clamped cubic spline, or Bernstein
    quintic (BPoly.from_derivatives)."""
    for seed in range(STATES):
        knots, v_max, a_max, v0, a0 = moving_state(np.random.default_rng(seed), 1, method)
        try:
            traj = planned(method, knots, v_max, a_max, v0, a0)
        except TrajectoryError:
            continue
        ends, q = [0.0, traj.duration], knots[:, 0]
        if method == "cubic":
            peer = CubicHermiteSpline(ends, q, [v0[0], 0.0])
        elif method == "spline":
            peer = CubicSpline(ends, q, bc_type=((1, v0[0]), (1, 0.0)))
        else:
            peer = BPoly.from_derivatives(ends, [[q[0], v0[0], a0[0]], [q[1], 0.0, 0.0]])
        t = np.linspace(0.0, traj.duration, 501)
        position, velocity, acceleration = traj.sample(t)
        scale = max(abs(q[1] - q[0]), 1.0)
        np.testing.assert_allclose(position[:, 0], peer(t), rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(velocity[:, 0], peer(t, 1), rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(acceleration[:, 0], peer(t, 2), rtol=0, atol=1e-7 * scale)


@pytest.mark.parametrize("method", METHODS + ("jerk_limited",))
def test_no_family_beats_the_trapezoid_from_the_state(method):
    """The trapezoid from the start velocity is the fastest of all motions within |v| <= v_max
    and |a| <= a_max (for jerk_limited, ruckig's time-optimal plan, with a jerk limit besides);
    with a jerk limit too high to matter it is jerk_limited's time (a0 = 0)."""
    for seed in range(STATES):
        knots, v_max, a_max, v0, a0 = moving_state(np.random.default_rng(seed), 1, method)
        jerk = {"max_jerk": 500 * a_max} if method == "jerk_limited" else {}
        try:
            traj = planned(method, knots, v_max, a_max, v0, a0, **jerk)
        except TrajectoryError as error:
            assert error.reason == "start_state"
            continue
        d, u = abs(knots[1, 0] - knots[0, 0]), abs(v0[0])
        fastest = trapezoid_time(d, u, v_max[0], a_max[0])
        assert traj.duration >= fastest * (1 - 1e-9)
        if method == "jerk_limited":
            quick = planned(method, knots, v_max, a_max, v0, 0 * a0, max_jerk=1e7 * a_max)
            assert quick.duration == pytest.approx(fastest, rel=1e-3)


@pytest.mark.parametrize("method", METHODS)
def test_a_barely_moving_start_takes_the_time_from_rest(method):
    """The timing is continuous in the start state: from 1e-12 rad/s toward the target the plan
    lasts what the plan from rest lasts."""
    for seed in range(STATES):
        knots, v_max, a_max, _, _ = moving_state(np.random.default_rng(seed), 7, method)
        creep = 1e-12 * np.sign(knots[1] - knots[0])
        moving = planned(method, knots, v_max, a_max, creep, 0 * creep)
        rest = plan(knots, None, method=method, max_velocity=v_max, max_acceleration=a_max)
        assert moving.duration == pytest.approx(rest.duration, rel=1e-6)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("joints, synchronize", CONFIGS)
def test_states_that_must_reverse_or_overshoot_brake_first(method, joints, synchronize):
    """Moving away from the target, or too fast to stop before it at max_acceleration: no
    monotone plan exists, start_state; the node's path (plan_joint_goal) then brakes with
    `stop` and plans from rest, so the joint turns once, where it stops."""
    for seed in range(STATES):
        rng = np.random.default_rng(seed)
        knots, v_max, a_max, v0, a0 = moving_state(rng, joints, method, toward=False)
        if seed % 2:  # toward it, but too fast: v^2 / 2a beyond the target
            k = rng.integers(joints)
            dq = knots[1, k] - knots[0, k]
            v_max[k] = 1.5 * np.sqrt(2 * a_max[k] * abs(dq))
            v0 = np.abs(v0) * np.sign(knots[1] - knots[0])
            v0[k] = np.sign(dq) * 1.2 * np.sqrt(2 * a_max[k] * abs(dq))
        with pytest.raises(TrajectoryError) as error:
            planned(method, knots, v_max, a_max, v0, a0, synchronize)
        assert error.value.reason == "start_state"
        brake = stop(knots[0], v0, a_max)
        t = np.linspace(0.0, brake.duration, 201)
        assert np.all(np.sign(v0) * brake.sample(t)[1] >= 0)  # the brake only slows down


@pytest.mark.parametrize("method", METHODS)
def test_a_preemption_at_speed_turns_once_at_most(method):
    """Through the node's planning (motion.plan_joint_goal): a running move preempted by goals
    ahead of it, behind it and beside it. The stream stays continuous (position and, but for
    the brake's step in acceleration, velocity), within the limits, and each joint's velocity
    changes sign at most once (where a joint that must turn stops)."""
    limits = Limits(lower=np.full(2, -10.0), upper=np.full(2, 10.0),
                         velocity=np.array([1.0, 1.5]), acceleration=np.array([2.0, 3.0]),
                         jerk=np.array([1e3, 1e3]))
    settings = Settings(interpolator=method)
    names = ["a", "b"]
    first = plan_joint_goal(JointGoal(names, [[2.0, -3.0]], [0.0]), names,
                            Motion(np.zeros(2)), 0.0, limits, settings, 1e-3)
    period = 1e-3
    for target in ([3.0, -4.0], [2.5, -3.5], [-1.0, 1.0], [1.5, -4.0], [1.2, -2.0]):
        start = 0.45 * first.end
        second = plan_joint_goal(JointGoal(names, [target], [0.0]), names, first, start,
                                 limits, settings, period)
        t = np.arange(start, second.end + period, period)
        q, qd = sampled(second, t)
        np.testing.assert_allclose(q[-1], target, atol=1e-9)
        assert np.all(np.abs(np.diff(q, axis=0)) <= limits.velocity * period * (1 + 1e-6))
        assert np.all(np.abs(np.diff(qd, axis=0)) <= limits.acceleration * period * (1 + 1e-6)
                      + 1e-12)
        moving = np.abs(qd) > 1e-9
        for k in range(2):
            signs = np.sign(qd[moving[:, k], k])
            assert np.count_nonzero(np.diff(signs)) <= 1, (method, target, k)


def sampled(motion, t):
    """Positions and velocities (K, J) of a Motion at times t (K,): each part from its start
    on, a later part over an earlier one (Motion.sample, for many times at once)."""
    q = np.tile(motion.hold_positions, (len(t), 1))
    qd = np.zeros_like(q)
    for part in motion.parts:
        at = t >= part.start
        pq, pqd, _ = part.trajectory.sample(t[at] - part.start)
        q[np.ix_(at, part.joints)], qd[np.ix_(at, part.joints)] = pq, pqd
    return q, qd


@pytest.mark.parametrize("method", METHODS)
def test_several_waypoints_from_a_moving_start(method):
    """Several knots from a moving start: the first segment from the state to knot 1 does not
    turn back (its velocity keeps its sign up to knot 1, where its end velocity lets it) or
    the plan brakes first; the limits hold and every knot is planned."""
    planned_states = 0
    for seed in range(STATES):
        rng = np.random.default_rng(seed)
        knots, v_max, a_max, v0, a0 = moving_state(rng, 3, method)
        knots = np.vstack([knots, knots[1] + np.cumsum(rng.uniform(-1.5, 1.5, (2, 3)), axis=0)])
        try:
            traj = planned(method, knots, v_max, a_max, v0, a0, synchronize=bool(seed % 2))
        except TrajectoryError as error:
            assert error.reason == "start_state"
            continue
        planned_states += 1
        t = np.linspace(0.0, traj.duration, SAMPLES)
        q, qd, qdd = traj.sample(t)
        np.testing.assert_allclose(qd[0], v0, atol=1e-12)
        assert np.all(np.abs(qd) <= v_max * (1 + 1e-9))
        assert np.all(np.abs(qdd) <= a_max * (1 + 1e-9))
        np.testing.assert_allclose(q[-1], knots[-1], atol=1e-9)
        sign = np.sign(knots[1] - knots[0])
        for k in range(3):
            coefficients = traj.polynomials(k)[1]
            if method == "lspb":  # the first blend runs from v0 to the first linear part's slope
                assert sign[k] * coefficients[1, 1] >= -1e-9
                continue
            first = t <= traj.knot_times[1, k]
            if sign[k] * qd[first, k][-1] >= 0:  # the spline's own via velocity may point back
                assert np.all(sign[k] * qd[first, k] >= -1e-9 * v_max[k])
    assert planned_states >= STATES // 3


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("velocity, acceleration, limit", [
    (1e300, 0.0, 1.0), (-1e300, 0.0, 1.0), (1e-300, 1e300, 1e308), (0.5, -1e300, 1e308),
    (1e-300, 0.0, 1e-300), (0.3, 0.0, 1e308), (1e12, 1e12, 1e308)])
@pytest.mark.parametrize("distance", [0.0, 1e-300, 1e-12, 0.7, 1e12])
def test_hostile_moving_starts_give_an_answer(method, velocity, acceleration, limit, distance):
    """Huge and tiny numbers from a moving start: a TrajectoryError with a documented reason,
    or a plan that starts from the state, ends at the target and keeps the limits."""
    knots = np.array([[0.0, 0.0], [distance, 0.3]])
    v0, a0 = np.array([velocity, 0.1]), np.array([acceleration, 0.0])
    try:
        traj = planned(method, knots, np.array([limit, 1.0]), np.array([limit, 2.0]), v0, a0)
    except TrajectoryError as error:
        assert error.reason in REASONS
        return
    assert 0 < traj.duration < np.inf
    t = np.linspace(0.0, traj.duration, 2001)
    q, qd, _ = traj.sample(t)
    assert np.isfinite(q).all() and np.isfinite(qd).all()
    np.testing.assert_allclose(qd[0], v0)
    np.testing.assert_allclose(q[-1], knots[1])
    assert np.all(np.abs(qd) <= np.array([limit, 1.0]) * (1 + 1e-9))


@pytest.mark.parametrize("method", METHODS)
def test_an_unlimited_joint_from_a_moving_start(method):
    """An infinite limit means unlimited: joint 1 has none on its velocity (and, but for LSPB's
    blends, none on its acceleration); the plan stays monotone within the other limits, or
    LSPB says what it lacks."""
    knots = np.array([[0.0, 0.0], [1.0, 0.5]])
    v_max, v0, a0 = np.array([1.0, np.inf]), np.array([0.5, 0.4]), np.zeros(2)
    for a_max in (np.array([2.0, 3.0]), np.array([2.0, np.inf])):
        try:
            traj = planned(method, knots, v_max, a_max, v0, a0)
        except TrajectoryError as error:
            assert method == "lspb" and np.isinf(a_max[1]) and error.reason == "missing_limit"
            continue
        assert_monotone_within_limits(traj, knots, v_max, a_max, v0, a0, method)


def test_non_finite_start_states_are_refused():
    for bad in (np.nan, np.inf, -np.inf):
        for field in ("start_velocity", "start_acceleration"):
            with pytest.raises(TrajectoryError) as error:
                plan([[0.0], [1.0]], None, method="quintic", max_velocity=1.0,
                     max_acceleration=2.0, **{field: [bad]})
            assert error.value.field == field and error.value.reason in REASONS
