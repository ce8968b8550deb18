"""The lecture's worked examples (degrees and seconds, as the lecture uses), to the exact values."""

import numpy as np
import pytest

from trajectory_server import lspb
from trajectory_server.interpolation import TrajectoryError, plan


def test_cubic_rest_to_rest_coefficients():
    # a0 = 15, a1 = 0, a2 = 3/9 * 60 = 20, a3 = -2/27 * 60 = -40/9 (the lecture rounds to -4.44).
    breaks, coeffs = plan([15, 75], [0, 3], method="cubic").polynomials(0)
    np.testing.assert_allclose(breaks, [0, 3])
    np.testing.assert_allclose(coeffs[0], [15, 0, 20, -40 / 9], rtol=0, atol=1e-12)


@pytest.mark.parametrize("t", [0, 1, 1.5, 2, 3])
def test_cubic_rest_to_rest_samples(t):
    # theta = 15 + 20 t^2 - (40/9) t^3, theta' = 40 t - (40/3) t^2, and theta'' = 40 - (80/3) t:
    # the lecture prints 40 - 26.4 t, a rounding slip of 3 * 2 * 4.44 = 26.64 and of -80/3.
    traj = plan([15, 75], [0, 3], method="cubic")
    q, qd, qdd = traj.sample([t])
    assert q[0, 0] == pytest.approx(15 + 20 * t**2 - 40 / 9 * t**3, abs=1e-12)
    assert qd[0, 0] == pytest.approx(40 * t - 40 / 3 * t**2, abs=1e-12)
    # At t = 3 too: sample(duration) is the plan's end state, -40 as the lecture's table says.
    assert qdd[0, 0] == pytest.approx(40 - 80 / 3 * t, abs=1e-12)
    q_after, qd_after, qdd_after = traj.sample([3.5])  # after the end: the hold, at rest
    assert (q_after[0, 0], qd_after[0, 0], qdd_after[0, 0]) == (75.0, 0.0, 0.0)


@pytest.mark.parametrize("theta0, theta_v, theta_g, tf", [(15, 75, 15, 1.5), (10, 35, 25, 2.0),
                                                         (-5, 3, 40, 0.7)])
def test_two_segment_spline_matches_closed_form(theta0, theta_v, theta_g, tf):
    # The lecture's solution for t_f1 = t_f2 = t_f. It prints a12 = (12 θv - 3 θg - θ0)/(4 tf^2),
    # a typo: the constraints (θ1(tf) = θv with a10 = θ0, a11 = 0 and a13 as printed) give
    # a12 = (12 θv - 3 θg - 9 θ0)/(4 tf^2), which is what we test.
    a1 = [theta0, 0, (12 * theta_v - 3 * theta_g - 9 * theta0) / (4 * tf**2),
          (-8 * theta_v + 3 * theta_g + 5 * theta0) / (4 * tf**3)]
    a2 = [theta_v, (3 * theta_g - 3 * theta0) / (4 * tf),
          (-12 * theta_v + 6 * theta_g + 6 * theta0) / (4 * tf**2),
          (8 * theta_v - 5 * theta_g - 3 * theta0) / (4 * tf**3)]
    traj = plan([theta0, theta_v, theta_g], [0, tf, 2 * tf], method="spline")
    t = np.linspace(0, 2 * tf, 401)[:-1]
    local = np.where(t < tf, t, t - tf)
    expected = np.where(t < tf, np.polyval(a1[::-1], local), np.polyval(a2[::-1], local))
    np.testing.assert_allclose(traj.sample(t)[0][:, 0], expected, rtol=0, atol=1e-10)
    # The typo'd coefficient would not reach the via point.
    wrong_a12 = (12 * theta_v - 3 * theta_g - theta0) / (4 * tf**2)
    assert abs(np.polyval([a1[3], wrong_a12, 0, theta0], tf) - theta_v) > 1e-3


def test_quintic_closed_form_equals_direct_solve():
    rng = np.random.default_rng(5)
    for _ in range(20):
        q0, q1, v0, v1, acc0, acc1 = rng.normal(size=6) * [1, 1, 2, 2, 5, 5]
        tf = rng.uniform(0.2, 4)
        rows = [[1, 0, 0, 0, 0, 0], [1, tf, tf**2, tf**3, tf**4, tf**5],
                [0, 1, 0, 0, 0, 0], [0, 1, 2 * tf, 3 * tf**2, 4 * tf**3, 5 * tf**4],
                [0, 0, 2, 0, 0, 0], [0, 0, 2, 6 * tf, 12 * tf**2, 20 * tf**3]]
        direct = np.linalg.solve(np.array(rows, dtype=float), [q0, q1, v0, v1, acc0, acc1])
        traj = plan([q0, q1], [0, tf], method="quintic", velocities=[v0, v1],
                    accelerations=[acc0, acc1])
        np.testing.assert_allclose(traj.polynomials(0)[1][0], direct, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("start, goal", [(15, 75), (75, 15)])
def test_lspb_single_segment_blend_time_and_feasibility_boundary(start, goal):
    # t_b = T/2 - sqrt(a^2 T^2 - 4 a |Δ|) / (2a); feasible iff a >= 4 |Δ| / T^2 = 80/3 here.
    # As printed the formula only holds for upward moves: 75 -> 15 takes the sign of Δ.
    T, a, d = 3.0, 50.0, abs(goal - start)
    tb = T / 2 - np.sqrt(a * a * T * T - 4 * a * d) / (2 * a)
    traj = plan([start, goal], [0, T], method="lspb", blend_acceleration=a)
    sign = np.sign(goal - start)
    q, qd, qdd = traj.sample([tb / 2, T / 2, T - tb / 2])
    np.testing.assert_allclose(qdd[:, 0], [sign * a, 0, -sign * a])
    assert qd[1, 0] == pytest.approx(sign * a * tb, abs=1e-12)
    assert q[1, 0] == pytest.approx((start + goal) / 2, abs=1e-12)
    a_min = 4 * d / T**2
    boundary = plan([start, goal], [0, T], method="lspb", blend_acceleration=a_min * (1 + 1e-9))
    assert boundary.sample([T])[0][0, 0] == pytest.approx(goal, abs=1e-9)
    assert boundary.peak_velocity[0] == pytest.approx(2 * d / T, rel=1e-4)  # triangular
    with pytest.raises(TrajectoryError) as error:
        plan([start, goal], [0, T], method="lspb", blend_acceleration=a_min * (1 - 1e-6))
    assert error.value.reason == "infeasible_blend"
    assert error.value.limit == pytest.approx(a_min, rel=1e-8)
    assert f"{a_min:.6g}" in str(error.value)


def test_lspb_multi_segment_example():
    # Path points 10, 35, 25, 10 degrees, durations 2, 1, 3 s, |a| = 50 deg/s^2. The lecture prints
    # t12 = 1.489 and t23 = 0.708 because it substituted t2 = 0.486 where its own formula gives
    # t2 = (-10 - 13.397)/(-50) = 0.468; the exact values are tested.
    q = np.array([[10.0], [35], [25], [10]])
    b = lspb.blends(q, np.array([[2.0], [1], [3]]), 50.0)
    np.testing.assert_allclose(b.blend_times[:, 0], [0.267949, 0.467949, 0.098275, 0.101725],
                               atol=5e-7)
    np.testing.assert_allclose(b.velocities[:, 0], [13.397460, -10, -5.086233], atol=5e-7)
    np.testing.assert_allclose(b.linear_times[:, 0], [1.498076, 0.716888, 2.849138], atol=5e-7)
    np.testing.assert_allclose(b.accelerations[:, 0], [50, -50, 50, 50])
    assert b.blend_times[0, 0] == pytest.approx(2 - np.sqrt(3), abs=1e-15)

    traj = plan(q, [0, 2, 3, 6], method="lspb", blend_acceleration=50)
    # Mid-linear velocities are the slopes; the blends accelerate at ±50.
    t1, t2, t3, t4 = b.blend_times[:, 0]
    mids = [t1 + 0.5 * 1.498076, 2 + t2 / 2 + 0.5 * 0.716888, 3 + t3 / 2 + 0.5 * 2.849138]
    np.testing.assert_allclose(traj.sample(mids)[1][:, 0], [13.397460, -10, -5.086233], atol=1e-5)
    np.testing.assert_allclose(traj.sample([t1 / 2, 2, 3, 6 - t4 / 2])[2][:, 0],
                               [50, -50, 50, 50])
    q_end, qd_end, _ = traj.sample([6])
    assert q_end[0, 0] == 10 and qd_end[0, 0] == 0
    # "The via points are not actually reached": at t = 2 s the blend rounds the corner below 35.
    assert traj.sample([2])[0][0, 0] < 35 - 1


def test_lspb_multi_segment_impossible_first_blend():
    # At |a| = 10 the first blend is impossible: t_d^2 = 4 < 2 * 25 / 10 = 5.
    with pytest.raises(TrajectoryError) as error:
        plan([10, 35, 25, 10], [0, 2, 3, 6], method="lspb", blend_acceleration=10)
    assert error.value.index == 0 and error.value.reason == "infeasible_blend"
    assert "segment 0" in str(error.value)
    a_min = error.value.limit
    assert a_min > 2 * 25 / 4  # more than the first blend alone needs: it must not overlap
    plan([10, 35, 25, 10], [0, 2, 3, 6], method="lspb", blend_acceleration=a_min * (1 + 1e-8))
    with pytest.raises(TrajectoryError):
        plan([10, 35, 25, 10], [0, 2, 3, 6], method="lspb", blend_acceleration=a_min * 0.999)


def test_lspb_pseudo_via_points_pass_exactly_through_every_waypoint():
    q = [10, 35, 25, 10]
    times = [0, 2, 3, 6]
    traj = plan(q, times, method="lspb", blend_acceleration=50, pass_through=True)
    np.testing.assert_allclose(traj.sample(times)[0][:, 0], q, rtol=0, atol=1e-9)
    # Each waypoint is passed at its own time on a straight part, at the heuristic via velocity:
    # 35 is a peak (slopes 12.5 and -10 change sign): velocity 0; at 25 the mean of -10 and -5.
    _, qd, qdd = traj.sample([2, 3])
    np.testing.assert_allclose(qd[:, 0], [0, -7.5], atol=1e-9)
    np.testing.assert_allclose(qdd[:, 0], [0, 0])


def test_normalized_and_non_normalized_movement():
    # Two joints, α 20 -> 40 and β 30 -> 80 degrees, both at most 10 deg/s, straight lines.
    free = plan([[20, 30], [40, 80]], method="linear", max_velocity=10, synchronize=False)
    np.testing.assert_allclose(free.knot_times[-1], [2, 5])
    assert free.duration == 5
    q, qd, _ = free.sample([1, 2, 3, 5])
    np.testing.assert_allclose(q, [[30, 40], [40, 50], [40, 60], [40, 80]])  # the lecture's table
    # At its arrival (t = 2) joint 0's end state as planned, the line's slope; then at rest.
    np.testing.assert_allclose(qd[:, 0], [10, 10, 0, 0])

    together = plan([[20, 30], [40, 80]], method="linear", max_velocity=10)
    assert together.duration == 5
    q, qd, _ = together.sample([1, 2, 3, 4, 5])
    np.testing.assert_allclose(q, [[24, 40], [28, 50], [32, 60], [36, 70], [40, 80]])
    np.testing.assert_allclose(qd[:-1], [[4, 10]] * 4)
