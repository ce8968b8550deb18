"""The pure core is total against hostile numbers: `plan`, `stop` and `jerk.brake` either
return a trajectory whose samples are finite, keep the limits and are continuous in position,
or raise TrajectoryError with a reason of errors.REASONS and the field that failed. Never
another exception, never a NaN sample, never a silent jump."""

import decimal
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from trajectory_server import jerk, lspb
from trajectory_server.errors import REASONS
from trajectory_server.interpolation import CORE_RANGE, METHODS, TrajectoryError, plan, stop
from trajectory_server.polynomial import LONG, peak_abs


LOW, HIGH = CORE_RANGE
HOSTILE = (0.0, 1e-300, 1e-200, 1e-12, 1e12, 1e154, 1e200, 1e308, math.inf, math.nan,
           0.5 * LOW, 2.0 * HIGH)
"""Magnitudes that break formulas (their squares or inverses leave floating point), and just
beyond the accepted range."""
EDGES = (0.0, 5e-324, 1e-300, LOW, 1e-6, 1e6, HIGH)
"""Magnitudes within the accepted range, at its edges: positions and knot values may be as small
as they like, limits and time steps (`POSITIVE_EDGES`) no smaller than its bottom."""
POSITIVE_EDGES = (LOW, 1e-6, 1e6, HIGH)
TOLERANCE = 1e-12
"""Relative, the limits': of velocity; of acceleration (1 + TOLERANCE)^2 - 1, since the stretch
that fits a plan is within TOLERANCE of max(|v| / v_max, sqrt(|a| / a_max)) (`_peak_ratio`)."""
ORDINARY = st.floats(0.05, 5.0)


def signed(magnitude):
    return st.tuples(magnitude, st.sampled_from([1.0, -1.0])).map(lambda m: m[0] * m[1])


def arrays(shape, value):
    return st.lists(value, min_size=math.prod(shape), max_size=math.prod(shape)).map(
        lambda x: np.array(x).reshape(shape))


@st.composite
def plan_inputs(draw, special, positive_special=None):
    """Knots, times, limits and states, each number ordinary or one of `special`'s
    magnitudes, for every method and option. Time steps and limits: of `positive_special`'s;
    by default (hostile) of `special`'s but 0, and now and then of either sign."""
    value = st.one_of(signed(ORDINARY), signed(ORDINARY), signed(st.sampled_from(special)))
    positive = st.one_of(ORDINARY, st.sampled_from(positive_special or special)).filter(
        lambda x: x != 0.0)
    if positive_special is None:
        positive = st.one_of(positive, positive, positive, value)

    def limits(joints):
        """None (unlimited), ordinary, or special limits, one or one per joint."""
        kind = draw(st.sampled_from(["none", "ordinary", "special", "special"]))
        if kind == "none":
            return None
        each = positive if kind == "special" else st.floats(0.5, 20.0)
        return draw(arrays((joints,), each) | each)

    method = draw(st.sampled_from(METHODS))
    n, joints = draw(st.integers(2, 4)), draw(st.integers(1, 2))
    times = None
    if draw(st.booleans()):
        times = np.concatenate([[0.0], np.cumsum(draw(arrays((n - 1,), positive)))])
    kwargs = dict(method=method, times=times,
                  max_velocity=limits(joints), max_acceleration=limits(joints),
                  synchronize=draw(st.booleans()),
                  on_limit=draw(st.sampled_from(["scale", "reject"])),
                  via_velocities=draw(st.sampled_from(["heuristic", "zero"])))
    positions = draw(arrays((n, joints), value))
    if method in ("cubic", "quintic", "jerk_limited", "spline") and draw(st.booleans()):
        velocities = draw(arrays((n, joints), value))
        if method == "spline":
            velocities[1:-1] = 0.0
        kwargs["velocities"] = velocities
    if method in ("quintic", "jerk_limited") and draw(st.booleans()):
        kwargs["accelerations"] = draw(arrays((n, joints), value))
    if method != "linear" and draw(st.booleans()):
        kwargs["start_velocity"] = draw(arrays((joints,), value))
    if method in ("quintic", "jerk_limited") and draw(st.booleans()):
        kwargs["start_acceleration"] = draw(arrays((joints,), value))
    if method == "lspb":
        kwargs["pass_through"] = draw(st.booleans())
        if draw(st.booleans()):
            kwargs["blend_acceleration"] = limits(joints)
    if method == "jerk_limited":
        kwargs["max_jerk"] = limits(joints)
    return positions, kwargs


def limit_of(value, joints):
    return np.full(joints, np.inf) if value is None else np.broadcast_to(
        np.asarray(value, dtype=float), (joints,))


def assert_refusal(error):
    assert error.reason in REASONS and error.reason != "internal", error
    if error.reason == "no_profile":  # jerk.py's ruckig failures name no field yet (reported)
        return
    assert isinstance(error.field, str) and error.field, error


def rounding_of_time(traj, joints, order):
    """Per joint, how far its derivative of `order` may move in 4 ulps of its last break: a
    bound on it over every piece (the sum over its coefficients c_k of k! / (k - order)! |c_k|
    h^(k - order)) times that."""
    bounds = np.zeros(joints)
    for k in range(joints):
        breaks, coefficients = traj.polynomials(k)
        h = np.diff(breaks)[:, None]
        powers = np.arange(coefficients.shape[1])
        factors = np.array([math.perm(int(p), order) for p in powers])
        terms = factors * np.abs(coefficients) * h ** np.maximum(powers - order, 0)
        bounds[k] = terms.sum(axis=1).max() * (4.0 * np.spacing(breaks[-1]))
    return bounds


def assert_keeps_the_contract(traj, positions, v_max, a_max):
    """Finite samples within the limits, the exact peaks and position bounds finite and true,
    and position continuous: every piece ends where the next starts, and the last where the
    hold is. Returns the positions' tolerance.

    To floating point: the limits to a relative TOLERANCE, positions to 1e-9 of the largest the
    plan passes; and to the resolution of its times: a piece's breaks are its start and end
    times rounded (`_knot_times`), so it is sampled up to a few ulps of the duration past the
    span it was made for, moving each derivative by the next one times that."""
    q = np.asarray(positions, dtype=float).reshape(len(positions), -1)
    joints = q.shape[1]
    duration = traj.duration
    assert math.isfinite(duration) and duration >= 0.0, duration
    knots = np.unique(traj.knot_times)
    grid = np.concatenate([[-1.0, 0.0], knots, np.linspace(0.0, duration, 201),
                           [duration, duration * (1 + 1e-9) + 1e-9, 2.0 * duration + 1.0]])
    p, v, a = traj.sample(grid)
    for what, values in (("position", p), ("velocity", v), ("acceleration", a)):
        assert np.isfinite(values).all(), what
    rounding = [rounding_of_time(traj, joints, order) for order in (1, 2, 3)]
    for what, values, limit, slack, power in (
            ("velocity", v, v_max, rounding[1], 1), ("acceleration", a, a_max, rounding[2], 2),
            ("peak velocity", traj.peak_velocity, v_max, rounding[1], 1),
            ("peak acceleration", traj.peak_acceleration, a_max, rounding[2], 2)):
        assert np.isfinite(values).all(), what
        bound = np.where(np.isfinite(limit), limit * (1 + TOLERANCE) ** power + slack, np.inf)
        assert (np.abs(values) <= bound).all(), (what, np.abs(values).max(axis=0), limit)
    scale = max(np.abs(q).max(), np.abs(traj.knot_positions).max(), np.abs(p).max())
    # The coefficient of t^5 is subnormal below the smallest normal float times duration^5
    # (plans last under LONG s; polynomials beyond it are Horner's, with no such coefficient).
    subnormal = np.finfo(float).tiny * min(max(1.0, duration), LONG) ** 5
    slack = 1e-9 * scale + rounding[0].max() + subnormal
    lower, upper = traj.position_bounds()
    assert np.isfinite(lower).all() and np.isfinite(upper).all()
    assert (p >= lower - slack).all() and (p <= upper + slack).all()
    np.testing.assert_allclose(p[0], q[0], rtol=0, atol=slack)   # at -1: the start
    np.testing.assert_array_equal(p[-1], q[-1])                   # after the end: the hold
    for k in range(joints):
        breaks, coefficients = traj.polynomials(k)
        h = np.diff(breaks)
        if (h > 0).any():  # pieces of no length are never sampled
            h, coefficients = h[h > 0], coefficients[h > 0]
        ends = np.array([np.polynomial.polynomial.polyval(x, c) for x, c in zip(h, coefficients)])
        np.testing.assert_allclose(coefficients[0, 0], q[0, k], rtol=0, atol=slack)
        np.testing.assert_allclose(coefficients[1:, 0], ends[:-1], rtol=0, atol=slack)
        np.testing.assert_allclose(ends[-1], q[-1, k], rtol=0, atol=slack)
    return slack


def vanishes(traj):
    """Whether a segment in which a joint moves lasts 0 s between its rounded knot times."""
    still = np.diff(traj.knot_times, axis=0) == 0
    return bool((still & (np.diff(traj.knot_positions, axis=0) != 0)).any())


def check_plan(positions, kwargs):
    """plan(positions, **kwargs) refuses with a reason, or keeps the contract: the limits
    (LSPB's blend acceleration too), and every knot at its time (but LSPB's, whose blends round
    them off)."""
    try:
        traj = plan(positions, **kwargs)
    except TrajectoryError as error:
        assert_refusal(error)
        return None
    assume(not vanishes(traj))  # a known limitation (`test_a_segment_shorter_than_...`)
    joints = np.shape(positions)[1]
    a_max = limit_of(kwargs.get("max_acceleration"), joints)
    if kwargs.get("blend_acceleration") is not None:
        a_max = np.minimum(a_max, limit_of(kwargs["blend_acceleration"], joints))
    slack = assert_keeps_the_contract(traj, positions,
                                      limit_of(kwargs.get("max_velocity"), joints), a_max)
    if kwargs["method"] != "lspb":
        for k in range(joints):
            reached = traj.sample(traj.knot_times[:, k])[0][:, k]
            np.testing.assert_allclose(reached, positions[:, k], rtol=0, atol=slack)
    return traj


@settings(max_examples=1000, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(inputs=plan_inputs(HOSTILE))
def test_plan_is_total(inputs):
    check_plan(*inputs)


@settings(max_examples=800, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(inputs=plan_inputs(EDGES, POSITIVE_EDGES))
def test_plans_at_the_edges_of_the_range_keep_the_contract(inputs):
    check_plan(*inputs)


@st.composite
def brake_inputs(draw, special=HOSTILE):
    """Position, velocity, acceleration (J,) and two limits (J,) or one, ordinary or special."""
    joints = draw(st.integers(1, 3))
    value = st.one_of(signed(ORDINARY), signed(st.sampled_from(special)))
    positive = st.one_of(ORDINARY, st.sampled_from(special)).filter(lambda x: x != 0.0)
    state = [draw(arrays((joints,), value)) for _ in range(3)]
    return (*state, *(draw(arrays((joints,), positive) | positive) for _ in range(2)))


def check_brake(brake, position, v_max, a_max):
    """brake() refuses with a reason, or keeps the contract from position (J,) to its rest."""
    try:
        traj = brake()
    except TrajectoryError as error:
        assert_refusal(error)
        return
    assert_keeps_the_contract(traj, np.stack([position, traj.knot_positions[-1]]), v_max, a_max)


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(inputs=brake_inputs())
def test_stop_is_total(inputs):
    """Speed only falls, at most at max_acceleration."""
    position, velocity, _, a_max, _ = inputs
    check_brake(lambda: stop(position, velocity, a_max), position,
                np.abs(velocity) * (1 + TOLERANCE), limit_of(a_max, len(position)))


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(inputs=brake_inputs())
def test_jerk_brake_is_total(inputs):
    """Finite and continuous, or refused; its limits are ruckig's (below)."""
    position, velocity, acceleration, a_max, j_max = inputs
    check_brake(lambda: jerk.brake(position, velocity, acceleration, a_max, j_max), position,
                np.full(len(position), np.inf), np.full(len(position), np.inf))


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(inputs=brake_inputs(POSITIVE_EDGES))
def test_jerk_brake_within_the_range_keeps_max_acceleration(inputs):
    """|acceleration| within max_acceleration, or the start's if beyond (ruckig brakes from
    there); speed may first grow (a start at speed, accelerating)."""
    position, velocity, acceleration, a_max, j_max = inputs
    check_brake(lambda: jerk.brake(position, velocity, acceleration, a_max, j_max), position,
                np.full(len(position), np.inf),
                np.maximum(limit_of(a_max, len(position)), np.abs(acceleration)))


# --- the cases found, each as it was on 97c9118 and as it is answered now -----------------------

CORE_METHODS = ("linear", "cubic", "spline", "quintic", "lspb")
"""The methods CORE_RANGE guards (jerk_limited has ruckig's own checks, `jerk`)."""


def refused(call, *args, **kwargs):
    with pytest.raises(TrajectoryError) as error:
        call(*args, **kwargs)
    assert_refusal(error.value)
    return error.value


@pytest.mark.parametrize("method", CORE_METHODS)
@pytest.mark.parametrize("positions, times, on_limit", [
    ([0.0, 1e300], [0.0, 1e-5], "scale"),          # was NaN samples (linear: 1e305 rad/s)
    ([0.0, 1e300, 0.0], [0.0, 1e-12, 2e-12], "reject"),  # spline: ValueError from argmin
    ([-1e155, 1e155], None, "scale"),              # squares overflow: NaN samples
])
def test_positions_beyond_the_range_are_refused(method, positions, times, on_limit):
    error = refused(plan, positions, times, method=method, max_velocity=1.0,
                    max_acceleration=1.0, on_limit=on_limit)
    k = int(np.argmax(np.abs(positions) > HIGH))
    assert (error.reason, error.field, error.index, error.joint, error.value, error.limit) == (
        "invalid_input", "positions", k, 0, positions[k], HIGH)


def test_times_beyond_the_range_are_too_long():
    """Was a spline over 1e308 s whose every sample is NaN."""
    error = refused(plan, [0.05, -0.05], [0.0, 1e308], method="spline")
    assert (error.reason, error.field, error.index, error.value, error.limit) == (
        "too_long", "times", 1, 1e308, HIGH)
    plan([0.05, -0.05], [0.0, HIGH], method="spline")  # the top itself is planned


@pytest.mark.parametrize("field, value, joint", [
    ("max_acceleration", 1e308, 0),  # LSPB through 3 knots: no motion, then a 2.1 rad jump
    ("blend_acceleration", 1e308, 0),
    ("max_velocity", 1e-100, 0),     # a 1.9e100 s quintic, NaN samples
    ("max_velocity", [math.inf, 2 * HIGH], 1),  # an unlimited joint is no reason
    ("max_acceleration", 0.5 * LOW, 0),
])
def test_limits_outside_the_range_are_refused(field, value, joint):
    limits = dict(max_velocity=1.0, max_acceleration=1e308 if field == "blend_acceleration"
                  else 1.0)
    limits[field] = value
    for method in ("lspb",) if field == "blend_acceleration" else CORE_METHODS[1:]:
        error = refused(plan, [[2.04, 0.0], [-0.51, 1.0], [-0.10, 0.5]], None, method=method,
                        **limits)
        assert (error.reason, error.field, error.joint, error.value) == (
            "invalid_input", "max_acceleration" if field == "blend_acceleration" else field,
            joint, np.broadcast_to(value, 2)[joint])


def test_unlimited_joints_are_within_the_range():
    traj = plan([[2.04, 0.0], [-0.51, 1.0], [-0.10, 0.5]], None, method="quintic",
                max_velocity=[math.inf, 1.0], max_acceleration=[1.0, math.inf])
    assert_keeps_the_contract(traj, traj.knot_positions, np.array([math.inf, 1.0]),
                              np.array([1.0, math.inf]))


def decimal_end_blend(td, dq, a):
    """The lecture's t = t_d - sqrt(t_d^2 - 2|dq|/a), in 60-digit decimals."""
    with decimal.localcontext() as context:
        context.prec = 60
        td, dq, a = (decimal.Decimal(float(x)) for x in (td, abs(dq), a))
        return float(td - (td * td - 2 * dq / a).sqrt())


@pytest.mark.parametrize("acceleration", [1e6, 1e9, HIGH])
def test_lspb_short_blends_keep_their_slopes_and_end_at_the_knot(acceleration):
    """Blends short against their segments (a t_d^2 >> |dq|) cancelled t_d against the root and
    lost a relative eps a t_d^2 / |dq| of each slope: on 97c9118, 3 knots from the limits at
    1e12 rad/s^2 ended 6e-4 rad off their last knot and peaked at 1.0000889 rad/s against 1, and
    2 knots in 100 s at 1e6 rad/s^2 ended 1.2e-7 rad off (at 1e14: no motion, then the whole
    1.4 rad in one step). The slopes against the formula in 60 digits, from the plan's own
    times."""
    q = np.array([2.04091912, -0.51474591, -0.09664706])
    for times in (None, [0.0, 1.0, 2.0]):
        traj = plan(q, times, method="lspb", max_velocity=1.0, max_acceleration=acceleration)
        breaks, coefficients = traj.polynomials(0)
        td = np.diff(traj.knot_times[:, 0])
        t1 = decimal_end_blend(td[0], q[1] - q[0], acceleration)
        slope = (q[1] - q[0]) / (td[0] - t1 / 2)
        assert coefficients[1, 1] == pytest.approx(slope, rel=1e-12)
        # to the resolution of the times: a blend ends within ulps of the duration of its time
        resolution = acceleration * 4.0 * np.spacing(traj.duration)
        assert traj.peak_velocity[0] <= 1.0 * (1 + TOLERANCE) + resolution
        end = np.polynomial.polynomial.polyval(breaks[-1] - breaks[-2], coefficients[-1])
        assert end == pytest.approx(q[-1], abs=1e-12)
    d, T = 1.4, 100.0
    traj = plan([0.3, 0.3 + d], [0.0, T], method="lspb", max_acceleration=acceleration)
    breaks, coefficients = traj.polynomials(0)
    tb = 0.5 * decimal_end_blend(T, 2 * d, acceleration)  # (T - sqrt(T^2 - 4d/a)) / 2
    assert coefficients[1, 1] == pytest.approx(acceleration * tb, rel=1e-12)
    end = np.polynomial.polynomial.polyval(breaks[-1] - breaks[-2], coefficients[-1])
    assert end == pytest.approx(0.3 + d, abs=1e-12)


def test_a_still_joint_needs_no_blend_search():
    """LSPB without acceleration limits blends each joint at 1.5 times the smallest that fits:
    for a joint that does not move every one does, and on 97c9118 the bisection for the
    smallest never ended (its midpoint rounds to 0, which fits nothing). Here more than 10,000
    blend computations count as hanging."""
    calls = []
    real = lspb.blends

    def counted(*args, **kwargs):
        calls.append(None)
        if len(calls) > 10_000:
            raise RuntimeError("the blend search does not end")
        return real(*args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(lspb, "blends", counted)
        traj = plan([[0.05, 0.0], [0.05, 1.0], [0.05, 0.5]], [0.0, 0.05, 0.1], method="lspb",
                    max_velocity=[0.5, 20.0], synchronize=False)
    q, v, _ = traj.sample(np.linspace(0.0, traj.duration, 101))
    np.testing.assert_array_equal(q[:, 0], 0.05)
    np.testing.assert_array_equal(v[:, 0], 0.0)


@pytest.mark.parametrize("method", CORE_METHODS[1:])
@pytest.mark.parametrize("times", [[0.0, 2.9], [0.0, 1.0, 2.9], None])
def test_start_states_beyond_the_limits_are_refused_at_once(method, times):
    """LSPB with given times started at 3.8 rad/s against max_velocity 3 and kept it (peak
    3.8 rad/s) on 97c9118; the others refused after a hundred stretches (no stretch of time
    changes a start state). Now all at once, `start_state`: the node brakes first."""
    q = [[1.2], [-2.9]] if times is None or len(times) == 2 else [[1.2], [0.0], [-2.9]]
    error = refused(plan, q, times, method=method, max_velocity=3.0, max_acceleration=8.27,
                    start_velocity=[-3.8])
    assert (error.reason, error.field, error.joint, error.value) == (
        "start_state", "start_velocity", 0, -3.8)


def test_peaks_of_nearly_quadratic_segments_are_exact():
    """A quintic whose knot accelerations act over 3.8e11 s (1e12 rad from its next knot): its
    velocity's derivative is a cubic with a cubic term 5e-10 of its largest, whose closed-form
    roots lost every digit (Cardano's shift c2 / 3c3 ~ 7e8), so the exact peak came out as
    5e-5 rad/s, and the plan peaked at 9.5e9 rad/s against max_velocity 4.9 on 97c9118."""
    v_max = 4.9123167010747935
    traj = plan([-1e12, 3.0334472495225095, 4.9123167010747935], None, method="quintic",
                max_velocity=v_max, max_acceleration=14.852969828288341,
                accelerations=np.full(3, 0.2668596666484966), synchronize=False,
                via_velocities="zero")
    assert traj.peak_velocity[0] <= v_max * (1 + TOLERANCE)
    _, v, _ = traj.sample(np.linspace(0.0, traj.duration, 100_001))
    assert np.abs(v).max() <= traj.peak_velocity[0] * (1 + 1e-12)
    # Nearly quadratic quartics: the exact peak is at least every sample of a fine grid, and
    # within that grid's resolution of its largest.
    rng = np.random.default_rng(7)
    x = np.linspace(0.0, 1.0, 200_001)
    for smallness in (1e-4, 1e-7, 1e-10, 1e-11):
        b = rng.normal(size=(20, 5))
        b[:, 4] *= smallness
        for row in b:
            grid = np.abs(np.polynomial.polynomial.polyval(x, row)).max()
            peak = peak_abs(row, 1.0)
            assert grid * (1 - 1e-15) <= peak <= grid * (1 + 1e-9), (row, peak, grid)


def test_plans_longer_than_long_keep_their_limits():
    """Knot accelerations of 1e12 rad/s^2 under max_velocity 1e-12 rad/s stretch a quintic to
    2.4e71 s: 1/h^5 underflowed to 0 and with it its highest coefficients, so on 97c9118 it
    sampled 3.7e-11 rad/s against the limit of 1e-12 and NaN at its end. Longer than LONG its
    coefficients and samples are computed in products that stay finite."""
    accelerations = [[-3.442822309787831, -0.48], [2.473719202524954, -1e12]]
    traj = plan([[-3.442822309787831, -0.48], [2.473719202524954, -1e12]], None,
                method="quintic", max_velocity=LOW, max_acceleration=15.077981577706865,
                synchronize=False, accelerations=accelerations)
    assert traj.duration > LONG
    assert_keeps_the_contract(traj, [[-3.442822309787831, -0.48], [2.473719202524954, -1e12]],
                              np.full(2, LOW), np.full(2, 15.077981577706865))


def test_stop_refuses_states_it_cannot_brake_from():
    """A NaN velocity made a NaN brake, and 1e154 rad/s one whose rest was 5e307 rad, on
    97c9118."""
    for velocity, reason, field in ((np.nan, "invalid_input", "velocity"),
                                    (np.inf, "invalid_input", "velocity"),
                                    (1e154, "invalid_input", "velocity"),
                                    (HIGH, "too_long", "max_acceleration")):
        error = refused(stop, [0.0], [velocity], [1e-300])
        assert (error.reason, error.field, error.joint) == (reason, field, 0)
    assert refused(stop, [np.nan], [1.0], [1.0]).field == "position"


def test_a_brake_at_a_tiny_limit_is_finite_to_its_end():
    """At 1e-300 rad/s^2 a brake from 1 rad/s lasts 1e300 s (the node's cancel never fails for
    its limit): on 97c9118 it sampled NaN from 1.3e154 s on, where t^2 overflows; now it stops
    where the closed form says, v0^2 / 2a = 5e299 rad, at rest."""
    brake = stop([0.25], [1.0], [1e-300])
    assert brake.duration == pytest.approx(1e300, rel=1e-15)
    q, v, a = brake.sample([0.5e300, brake.duration, 2e300])
    assert np.isfinite(q).all() and np.isfinite(v).all() and np.isfinite(a).all()
    np.testing.assert_allclose(q[:, 0], [0.25 + 0.375e300, 0.5e300, 0.5e300], rtol=1e-12)
    np.testing.assert_allclose(v[:, 0], [0.5, 0.0, 0.0], rtol=1e-12, atol=1e-15)
    assert_keeps_the_contract(brake, brake.knot_positions, np.ones(1), np.full(1, 1e-300))


@pytest.mark.xfail(strict=True, reason="interpolation: segments are made for their durations h "
                   "but sampled between their knot times cumsum(h), rounded: one shorter than "
                   "an ulp of its start time vanishes (left to the restructured fit)")
def test_a_segment_shorter_than_an_ulp_of_its_start_time_is_not_lost():
    """Within the range, 1e6 rad at 1e-12 rad/s lasts 1.5e18 s a segment, and the last one,
    8.6 s of joint 1, ends at 3e18 + 8.6 = 3e18 s: its 6.1 rad move is a jump at one instant.
    Either refused or continuous; made on the represented durations diff(cumsum(h)) (and so on
    diff(k t) when stretched), the segment would be refused or kept."""
    positions = [[5e-324, -1e-06], [-1e6, 1e-300], [1e-12, -1.3149540056152291],
                 [1e-12, 4.769076757877891]]
    try:
        traj = plan(positions, None, method="cubic", max_velocity=[LOW, 1.0522850089616829],
                    max_acceleration=1.768817835736963, on_limit="reject")
    except TrajectoryError as error:
        assert_refusal(error)
        return
    assert not vanishes(traj)
