"""Properties of every interpolator over seeded random inputs: boundary values, continuity class,
derivatives consistent with positions, and limits that hold everywhere, not only at the knots."""

import numpy as np
import pytest

from trajectory_server.interpolation import METHODS, TrajectoryError, plan

POLYNOMIAL = ("linear", "cubic", "spline", "quintic")
EPS = 1e-7


def random_goal(seed, n=None, j=3):
    rng = np.random.default_rng(seed)
    n = n or int(rng.integers(2, 8))
    q = np.cumsum(rng.normal(size=(n, j)), axis=0)
    times = np.concatenate([[0], np.cumsum(rng.uniform(0.3, 2.0, size=n - 1))])
    return rng, q, times


def one_sided(traj, t):
    """Samples just before and just after each time t."""
    return traj.sample(t - EPS), traj.sample(t + EPS)


@pytest.mark.parametrize("method", POLYNOMIAL)
@pytest.mark.parametrize("seed", range(5))
def test_knots_are_reached_at_their_times(method, seed):
    _, q, times = random_goal(seed)
    traj = plan(q, times, method=method)
    np.testing.assert_allclose(traj.sample(times)[0], q, rtol=0, atol=1e-9)
    assert traj.duration == pytest.approx(times[-1])


@pytest.mark.parametrize("method", ("cubic", "quintic"))
def test_given_knot_velocities_and_accelerations_are_met(method):
    rng, q, times = random_goal(11, n=5)
    v = rng.normal(size=q.shape)
    a = rng.normal(size=q.shape) if method == "quintic" else None
    traj = plan(q, times, method=method, velocities=v, accelerations=a)
    inner = times[:-1] + EPS * 0  # the start of each segment, and the end of the last one
    _, qd, qdd = traj.sample(inner)
    np.testing.assert_allclose(qd, v[:-1], atol=1e-9)
    (_, qd_left, qdd_left), _ = one_sided(traj, times[1:])
    np.testing.assert_allclose(qd_left, v[1:], atol=1e-5)
    if method == "quintic":
        np.testing.assert_allclose(qdd, a[:-1], atol=1e-9)
        np.testing.assert_allclose(qdd_left, a[1:], atol=1e-4)


@pytest.mark.parametrize("method, smooth_orders", [("linear", 0), ("cubic", 1), ("spline", 2),
                                                   ("quintic", 2)])
@pytest.mark.parametrize("seed", range(4))
def test_continuity_class_at_the_knots(method, smooth_orders, seed):
    _, q, times = random_goal(seed, n=6)
    traj = plan(q, times, method=method)
    before, after = one_sided(traj, times[1:-1])
    scale = [1, 10, 100]  # what one EPS step of a bounded derivative may change
    for order in range(3):
        jump = np.abs(before[order] - after[order]).max()
        if order <= smooth_orders:
            assert jump < 1e-4 * scale[order], (order, jump)
        elif order == smooth_orders + 1:
            assert jump > 1e-3, (order, jump)  # the next derivative really does jump somewhere


def test_lspb_is_c1():
    _, q, times = random_goal(3, n=5, j=2)
    traj = plan(q, times, method="lspb", blend_acceleration=200)
    knots = np.unique(traj.polynomials(0)[0][1:-1])
    before, after = one_sided(traj, knots)
    assert np.abs(before[0] - after[0]).max() < 1e-5
    assert np.abs(before[1] - after[1]).max() < 1e-3


def test_lspb_without_an_acceleration_plans_a_joint_that_never_moves():
    """Neither blend_acceleration nor max_acceleration: each joint blends at 1.5x the smallest
    acceleration that fits its blends; for a joint that never moves any acceleration fits, and
    the search for the smallest ended in an endless loop once halving hit the smallest float."""
    q = np.array([[0.3, 0.0], [0.3, 0.7], [0.3, 0.07]])
    times = [0.0, 0.1, 0.4]
    traj = plan(q, times, method="lspb")
    t = np.linspace(0.0, 0.4, 401)
    position, velocity, acceleration = traj.sample(t)
    assert traj.time_scale == 1.0 and traj.duration == 0.4
    assert np.all(position[:, 0] == 0.3) and np.all(velocity[:, 0] == 0.0)
    assert np.all(acceleration[:, 0] == 0.0)
    assert np.all(np.isfinite(position)) and traj.sample(0.4)[0][0, 1] == pytest.approx(0.07)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("synchronize", [True, False])
def test_sample_agrees_with_finite_differences(method, synchronize):
    rng, q, _ = random_goal(7, n=5)
    traj = plan(q, None, method=method, max_velocity=rng.uniform(0.5, 2, 3),
                max_acceleration=rng.uniform(1, 5, 3), synchronize=synchronize, max_jerk=50.0)
    t = rng.uniform(0, traj.duration, 400)
    h = 1e-6
    q0, qd0, qdd0 = traj.sample(t)
    qp, qdp, _ = traj.sample(t + h)
    qm, qdm, _ = traj.sample(t - h)
    near_break = np.zeros(len(t), dtype=bool)
    for k in range(q.shape[1]):
        breaks = traj.polynomials(k)[0]
        near_break |= np.min(np.abs(t[:, None] - breaks[None, :]), axis=1) < 3 * h
    ok = ~near_break
    np.testing.assert_allclose(((qp - qm) / (2 * h))[ok], qd0[ok], atol=1e-6)
    if method != "linear":
        np.testing.assert_allclose(((qdp - qdm) / (2 * h))[ok], qdd0[ok], atol=1e-4)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("synchronize", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_limits_hold_on_a_dense_grid_when_times_come_from_limits(method, synchronize, seed):
    rng, q, _ = random_goal(seed)
    v_max = rng.uniform(0.3, 2.0, q.shape[1])
    a_max = rng.uniform(0.5, 6.0, q.shape[1])
    traj = plan(q, None, method=method, max_velocity=v_max, max_acceleration=a_max,
                synchronize=synchronize, max_jerk=rng.uniform(5.0, 50.0, q.shape[1]))
    t = np.linspace(-0.1, traj.duration + 0.1, 200001)
    qs, qd, qdd = traj.sample(t)
    assert np.all(np.abs(qd).max(axis=0) <= v_max * (1 + 1e-9))
    if method != "linear":
        assert np.all(np.abs(qdd).max(axis=0) <= a_max * (1 + 1e-9))
    np.testing.assert_allclose(qs[-1], q[-1], atol=1e-9)
    # The exact peaks the trajectory reports agree with the grid.
    np.testing.assert_allclose(traj.peak_velocity, np.abs(qd).max(axis=0), rtol=1e-4, atol=1e-9)


@pytest.mark.parametrize("method, peak_v, peak_a", [("cubic", 1.5, 6.0), ("spline", 1.5, 6.0),
                                                   ("quintic", 1.875, 10 / np.sqrt(3))])
def test_two_knot_duration_is_the_exact_minimum(method, peak_v, peak_a):
    # T = max(peak_v Δ / v, sqrt(peak_a Δ / a)) for each joint; the slowest sets the pace.
    d = np.array([1.0, 0.2, 3.0])
    v_max = np.array([2.0, 1.0, 1.0])
    a_max = np.array([1.0, 5.0, 40.0])
    traj = plan(np.stack([np.zeros(3), d]), None, method=method, max_velocity=v_max,
                max_acceleration=a_max)
    per_joint = np.maximum(peak_v * d / v_max, np.sqrt(peak_a * d / a_max))
    assert traj.duration == pytest.approx(per_joint.max(), rel=1e-12)
    slowest = np.argmax(per_joint)
    tight = max(traj.peak_velocity[slowest] / v_max[slowest],
                traj.peak_acceleration[slowest] / a_max[slowest])
    assert tight == pytest.approx(1.0, rel=1e-9)
    free = plan(np.stack([np.zeros(3), d]), None, method=method, max_velocity=v_max,
                max_acceleration=a_max, synchronize=False)
    np.testing.assert_allclose(free.knot_times[-1], per_joint, rtol=1e-12)


@pytest.mark.parametrize("d, duration", [(5.0, 5.0 / 1.0 + 1.0 / 2.0),  # cruises at v
                                         (0.2, 2 * np.sqrt(0.2 / 2.0))])  # triangular
def test_two_knot_lspb_minimum_time(d, duration):
    traj = plan([0.0, d], None, method="lspb", max_velocity=1.0, max_acceleration=2.0)
    assert traj.duration == pytest.approx(duration, rel=1e-12)
    assert traj.peak_velocity[0] == pytest.approx(min(1.0, np.sqrt(d * 2.0)), rel=1e-9)


def test_linear_minimum_time_from_velocity_alone():
    traj = plan([[0, 0], [2, -1]], None, method="linear", max_velocity=[1, 4])
    assert traj.duration == pytest.approx(2.0)


@pytest.mark.parametrize("method", ("cubic", "spline", "quintic", "lspb"))
def test_on_limit_scale_stretches_uniformly_by_the_smallest_factor(method):
    _, q, times = random_goal(21, n=4, j=2)
    v_max, a_max = np.array([0.4, 0.5]), np.array([0.8, 1.0])
    traj = plan(q, times, method=method, max_velocity=v_max, max_acceleration=a_max)
    assert traj.time_scale > 1
    np.testing.assert_allclose(traj.knot_times[:, 0], times * traj.time_scale, rtol=1e-12)
    t = np.linspace(0, traj.duration, 100001)
    _, qd, qdd = traj.sample(t)
    v_ratio = np.abs(qd).max(axis=0) / v_max
    a_ratio = np.abs(qdd).max(axis=0) / a_max
    assert np.all(v_ratio <= 1 + 1e-9) and np.all(a_ratio <= 1 + 1e-9)
    if method != "lspb":  # the smallest stretch: some limit is reached
        assert max(v_ratio.max(), a_ratio.max()) > 0.999
    else:  # LSPB keeps its blend acceleration: its velocity limit is the binding one
        assert v_ratio.max() > 0.999


def test_on_limit_scale_scales_given_velocities_and_accelerations():
    q = np.array([[0.0], [1.0], [3.0]])
    v = np.array([[0.0], [2.0], [0.0]])
    a = np.array([[0.0], [1.0], [0.0]])
    traj = plan(q, [0, 1, 2], method="quintic", velocities=v, accelerations=a,
                max_velocity=1.0, max_acceleration=100)
    k = traj.time_scale
    assert k > 1
    _, qd, qdd = traj.sample([k * 1.0])
    assert qd[0, 0] == pytest.approx(2.0 / k, rel=1e-9)
    assert qdd[0, 0] == pytest.approx(1.0 / k**2, rel=1e-9)


def test_on_limit_reject_names_joint_segment_peak_and_limit():
    q = np.array([[0.0, 0.0], [0.1, 2.0], [0.2, 2.5]])
    with pytest.raises(TrajectoryError) as error:
        plan(q, [0, 1, 2], method="quintic", max_velocity=[1.0, 1.0], on_limit="reject")
    e = error.value
    assert (e.reason, e.joint, e.index, e.limit) == ("velocity_limit", 1, 0, 1.0)
    assert e.value > 1.0 and "joint 1" in str(e) and "segment 0" in str(e)
    # A peak between the knots counts, even where every knot velocity is within the limit.
    with pytest.raises(TrajectoryError) as error:
        plan([[0.0], [1.0]], [0, 1], method="cubic", max_velocity=1.4, on_limit="reject")
    assert error.value.value == pytest.approx(1.5)
    with pytest.raises(TrajectoryError) as error:
        plan([[0.0], [1.0]], [0, 1], method="cubic", max_acceleration=5.9, on_limit="reject")
    assert error.value.reason == "acceleration_limit" and error.value.value == pytest.approx(6)


def test_non_synchronized_joints_arrive_on_their_own_and_hold():
    q = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.0], [2.0, 0.0, 0.0]])
    traj = plan(q, None, method="quintic", max_velocity=1.0, max_acceleration=2.0,
                synchronize=False)
    arrivals = traj.knot_times[-1]
    assert arrivals[0] > arrivals[1] > arrivals[2]
    assert traj.duration == pytest.approx(arrivals[0])
    t = np.array([arrivals[1], (arrivals[1] + arrivals[0]) / 2])
    qs, qd, qdd = traj.sample(t)
    np.testing.assert_allclose(qs[:, 1], 0.0, atol=1e-12)
    assert np.all(qd[:, 1] == 0) and np.all(qdd[:, 1] == 0)
    assert abs(qd[1, 0]) > 0


@pytest.mark.parametrize("method", METHODS)
def test_sampling_order_does_not_matter(method):
    rng, q, times = random_goal(4, n=30)
    limits = dict(max_velocity=1e3, max_acceleration=1e4, max_jerk=1e5)  # they hold the times
    traj = plan(q, times, method=method, blend_acceleration=500 if method == "lspb" else None,
                **(limits if method == "jerk_limited" else {}))
    t = np.linspace(-1, times[-1] + 1, 5000)
    shuffled = rng.permutation(len(t))
    for a, b in zip(traj.sample(t), traj.sample(t[shuffled])):
        np.testing.assert_allclose(a[shuffled], b, rtol=0, atol=1e-12)
    for a, b in zip(traj.sample(t[:5]), traj.sample(t)):  # the small-batch path
        np.testing.assert_allclose(a, b[:5], rtol=0, atol=1e-12)


def test_before_start_is_the_start_state_and_after_end_the_goal_at_rest():
    _, q, times = random_goal(9, n=3)
    traj = plan(q, times, method="quintic")
    qs, qd, qdd = traj.sample([-5.0, times[-1], times[-1] + 5])
    np.testing.assert_allclose(qs, [q[0], q[-1], q[-1]], atol=1e-12)
    assert np.all(qd == 0) and np.all(qdd[1:] == 0)


@pytest.mark.parametrize("degree", (2, 4))
@pytest.mark.parametrize("synchronize", [True, False])
@pytest.mark.parametrize("seed", range(20))
def test_peak_ratio_is_the_exact_maximum_where_the_limits_are_exceeded(degree, synchronize, seed):
    """The bounded fast path (exact roots only where a bound can reach the maximum) agrees with
    solving every segment, including segments whose peaks lie just over and just under each
    other's, at the ends or inside; where the limits hold it may give a bound that holds too."""
    from trajectory_server.limits import LIMIT_TOLERANCE
    from trajectory_server.plan_candidates import _peak_ratio
    from trajectory_server.polynomial import derivative, peak_abs, peak_bounds
    rng = np.random.default_rng(seed)
    velocity = rng.normal(size=(30, 4, degree + 1)) * rng.uniform(0.1, 10, size=(1, 4, 1))
    h = rng.uniform(0.1, 3.0, size=(30, 4))
    # Rescale a few segments so their exact peaks tie a neighbour's to within 1e-13 either way.
    exact = peak_abs(velocity, h)
    for joint in range(4):
        best = int(np.argmax(exact[:, joint]))
        other = (best + 1 + seed) % 30
        velocity[other, joint] *= (exact[best, joint] / exact[other, joint]
                                   * (1 + (-1) ** seed * 1e-13))
    velocity[0, 0, 1:] = 0.0  # a constant: the peak at both ends
    acceleration = derivative(velocity)
    peak_v, peak_a = peak_abs(velocity, h), peak_abs(acceleration, h)
    # Limits that bind somewhere, that hold everywhere, and that bind on joints 0 and 2 only.
    for loose in (np.ones(4), np.full(4, 3.0), np.array([1.0, 3.0, 1.0, 3.0])):
        v_max = peak_v.max() * rng.uniform(0.3, 1.3, 4) * loose
        a_max = peak_a.max() * rng.uniform(0.3, 1.3, 4) * loose ** 2
        brute = np.maximum(peak_v / v_max, np.sqrt(peak_a / a_max)).max(axis=0)
        expected = np.full(4, brute.max()) if synchronize else brute
        bounds = (peak_bounds(velocity, h), peak_bounds(acceleration, h))
        ratio = _peak_ratio(bounds, v_max, a_max, synchronize)
        over = expected > 1 + LIMIT_TOLERANCE
        np.testing.assert_allclose(ratio[over], expected[over], rtol=1e-14)
        assert np.all(ratio[~over] <= 1 + LIMIT_TOLERANCE)
        assert np.all(ratio >= expected * (1 - 1e-12))


@pytest.mark.parametrize("synchronize", [True, False])
def test_peak_ratio_solves_past_a_loose_top_bound_while_another_joint_holds(synchronize):
    """Joint 0's segment with the largest upper bound, 4 x^2 (1 - x) (bound 0.625, peak 16/27 at
    x = 2/3), is not the one with the largest peak, 0.61 x (0.61 at x = 1); joint 1 holds its
    limit. The ratio is 0.61 / 0.5 all the same."""
    from trajectory_server.plan_candidates import _peak_ratio
    from trajectory_server.polynomial import derivative, peak_bounds
    velocity = np.zeros((2, 2, 4))  # (segments, joints, cubic coefficients), h = 1 s
    velocity[0, 0, 2:] = 4.0, -4.0
    velocity[1, 0, 1] = 0.61
    velocity[:, 1, 1] = 0.1
    bounds = (peak_bounds(velocity, 1.0), peak_bounds(derivative(velocity), 1.0))
    assert bounds[0].upper[0, 0] > bounds[0].upper[1, 0] > 16 / 27  # the premise
    ratio = _peak_ratio(bounds, np.array([0.5, 1.0]), np.full(2, np.inf), synchronize)
    np.testing.assert_allclose(ratio, [1.22, 1.22 if synchronize else 0.1], rtol=1e-14)


def awkward_polynomials(rng, degree, count):
    """Random polynomials on [0, 1] of the given degree, ascending, with some whose derivative has
    a double root inside, a root at an end, a nearly vanishing leading term, or is 0."""
    b = rng.normal(size=(count, degree + 1)) * rng.uniform(0.01, 100, size=(count, 1))
    if degree >= 3:  # p' = (x - r)^2 (x - s) or, degree 3, (x - r)^2
        for row in b[:count // 4]:
            r, s = rng.uniform(-0.2, 1.2, 2)
            slope = np.polynomial.polynomial.polyfromroots([r, r, s][:degree - 1])
            row[1:] = slope / np.arange(1, degree + 1) * row[-1]
    if degree >= 2:
        b[count // 4: count // 3, -1] *= 1e-13
        b[count // 3: count // 2, 1] = 0.0  # p'(0) = 0
    b[-1, 1:] = 0.0
    return b


@pytest.mark.parametrize("degree", range(5))
@pytest.mark.parametrize("seed", range(4))
def test_peak_abs_is_the_largest_value_on_the_segment(degree, seed):
    """The scalar exact solver against an independent one (numpy's companion-matrix roots of p',
    polished by Newton steps, every root's real part clipped into [0, 1]: any point there bounds
    the peak from below, and the real roots are among them), and never below a dense sampling,
    on [0, h] with h != 1."""
    from trajectory_server.polynomial import peak_abs
    rng = np.random.default_rng(seed)
    b = awkward_polynomials(rng, degree, 200)
    h = rng.uniform(0.1, 3.0, size=200)
    coeffs = b / h[:, None] ** np.arange(degree + 1)
    x = np.linspace(0.0, 1.0, 2001)
    for row, peak in zip(b, peak_abs(coeffs, h)):
        p = np.polynomial.Polynomial(row)
        roots = p.deriv().roots() if degree >= 2 and np.any(row[2:]) else []
        inside = np.real(roots)
        for _ in range(3):
            with np.errstate(invalid="ignore", divide="ignore"):
                step = p.deriv()(inside) / p.deriv(2)(inside)
            inside = np.where(np.isfinite(step), inside - step, inside)
        inside = np.clip(inside, 0.0, 1.0)
        reference = np.abs(p(np.array([0.0, 1.0, *inside]))).max()
        assert peak == pytest.approx(reference, rel=1e-9, abs=1e-12 * np.abs(row).max())
        assert peak >= np.abs(p(x)).max() * (1 - 1e-12)


@pytest.mark.parametrize("degree", (3, 4))
@pytest.mark.parametrize("seed", range(10))
def test_largest_peaks_agrees_with_solving_every_segment(degree, seed):
    """largest_peaks (bounds as a filter, exact solves in order of the upper bound) gives each
    joint's largest exact peak and its first segment, with exact and near ties between segments."""
    from trajectory_server.polynomial import largest_peaks, peak_abs, peak_bounds
    rng = np.random.default_rng(seed)
    coeffs = rng.normal(size=(40, 3, degree + 1))
    h = rng.uniform(0.2, 2.0, size=(40, 3))
    coeffs[7], h[7] = coeffs[3], h[3]                    # exact ties: the first segment counts
    coeffs[9] = coeffs[5] * (1 + (-1) ** seed * 1e-13)   # near ties either way
    h[9] = h[5]
    exact = peak_abs(coeffs, h)
    for joint in range(3):  # the largest peak tied, exactly and nearly, by a later segment
        best = int(np.argmax(exact[:, joint]))
        other = (best + 1 + seed) % 40
        coeffs[other, joint] = coeffs[best, joint] * (1.0 if seed % 3 == 0 else 1 + 1e-13)
        h[other, joint] = h[best, joint]
    exact = peak_abs(coeffs, h)
    peak, segment = largest_peaks(peak_bounds(coeffs, h), 0.0)
    np.testing.assert_array_equal(peak, exact.max(axis=0))
    np.testing.assert_array_equal(segment, exact.argmax(axis=0))


@pytest.mark.parametrize("degree", (1, 3, 5))
@pytest.mark.parametrize("seed", range(6))
def test_derivative_bounds_hold_the_exact_peaks(degree, seed):
    """derivative_bounds of segments in unit form (p = sum_k b_k x^k, x = t/h) against the exact
    peaks of |v| and |a| of the same segments' time coefficients b_k / h^k (`peak_abs`): equal
    for linear and cubic segments, around them for quintics (lower <= peak <= upper), whose
    solve(i) gives the peak itself; segments include a vertex inside, one at an end, and none."""
    from trajectory_server.polynomial import derivative, derivative_bounds, peak_abs
    rng = np.random.default_rng(seed)
    unit = rng.normal(size=(degree + 1, 30, 3)) * rng.uniform(0.01, 10, size=(1, 30, 3))
    if degree >= 3:
        unit[3, :5] = 0.0          # P'' constant: no vertex of P' inside
        unit[2:, 5] = 0.0          # a straight line
    h = rng.uniform(0.05, 3.0, size=(30, 1 if seed % 2 else 3))  # shared by the joints, or not
    powers = np.broadcast_to(h, (30, 3))[..., None] ** np.arange(degree + 1)  # h^k
    coeffs = np.moveaxis(unit, 0, -1) / powers
    velocity = derivative(coeffs)
    exact_v, exact_a = peak_abs(velocity, h), peak_abs(derivative(velocity), h)
    bounds_v, bounds_a = derivative_bounds(unit, h)
    for bounds, exact in ((bounds_v, exact_v), (bounds_a, exact_a)):
        if degree <= 3:
            np.testing.assert_allclose(bounds.upper, exact, rtol=1e-12, atol=1e-300)
            np.testing.assert_allclose(bounds.lower, exact, rtol=1e-12, atol=1e-300)
        else:
            assert np.all(bounds.upper >= exact * (1 - 1e-12))
            assert np.all(bounds.lower <= exact * (1 + 1e-12))
            solved = np.array([bounds.solve(i) for i in range(exact.size)]).reshape(exact.shape)
            np.testing.assert_allclose(solved, exact, rtol=1e-12)
    upper_only = derivative_bounds(unit, h, lower=False)
    for bounds, quantity in zip(upper_only, (bounds_v, bounds_a)):
        np.testing.assert_array_equal(bounds.upper, quantity.upper)


def test_on_limit_reject_names_the_first_of_equal_peaks():
    """Segments with the same exact peak: the first segment, then the first joint, is named."""
    q = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    for method in POLYNOMIAL:
        with pytest.raises(TrajectoryError) as error:
            plan(q, [0, 1, 2, 3, 4], method=method, max_velocity=0.5, on_limit="reject")
        assert (error.value.index, error.value.joint) == (0, 0)


@pytest.mark.parametrize("method", POLYNOMIAL)
@pytest.mark.parametrize("synchronize", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_stretch_by_scaled_coefficients_is_the_plan_on_stretched_times(method, synchronize, seed):
    """on_limit="scale" stretches the segments' durations (h -> k h, the same path in x = t/h)
    instead of planning again: the same trajectory as planning on times k t with velocities v / k
    and accelerations a / k^2."""
    rng, q, times = random_goal(seed, n=6)
    given = {}
    if method in ("cubic", "quintic"):
        given["velocities"] = rng.normal(size=q.shape)
    if method == "quintic":
        given["accelerations"] = rng.normal(size=q.shape)
    v_max, a_max = rng.uniform(0.2, 1.0, 3), rng.uniform(0.2, 2.0, 3)
    traj = plan(q, times, method=method, max_velocity=v_max, max_acceleration=a_max,
                synchronize=synchronize, **given)
    assert traj.time_scale > 1
    t = np.linspace(0, traj.duration, 997)
    for joint in range(q.shape[1]):  # the joints are independent given their knot times
        k = traj.knot_times[-1, joint] / times[-1]
        again = plan(q[:, [joint]], times * k, method=method,
                     **{key: value[:, [joint]] / k ** (2 if key == "accelerations" else 1)
                        for key, value in given.items()})
        for ours, theirs in zip(traj.sample(t), again.sample(t)):
            np.testing.assert_allclose(ours[:, joint], theirs[:, 0], rtol=0, atol=1e-9)
