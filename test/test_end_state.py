"""sample(duration) is the plan's end state as planned, and only after the end the hold
(issue 12, item 3). Peers agree: scipy's splines evaluate their last piece at the end."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from trajectory_server.interpolation import plan, stop

LIMITS = dict(max_velocity=[1.0, 2.0], max_acceleration=[3.0, 4.0], max_jerk=[30.0, 40.0])


def test_the_lecture_cubic_ends_at_minus_40():
    # theta'' = 40 - (80/3) t: at t = 3, -40 deg/s^2, as the lecture's table lists.
    traj = plan([15, 75], [0, 3], method="cubic")
    q, qd, qdd = traj.sample([3.0, 3.0 + 1e-9])
    assert (q[0, 0], qd[0, 0]) == (75.0, 0.0)
    assert qdd[0, 0] == pytest.approx(-40.0, abs=1e-12)
    assert (q[1, 0], qd[1, 0], qdd[1, 0]) == (75.0, 0.0, 0.0)  # after the end: the hold


def test_the_spline_ends_as_scipys_clamped_spline_does():
    q = np.array([[0.0, 1.0], [0.7, -0.2], [0.3, 0.4], [1.1, 0.9]])
    times = [0.0, 1.0, 2.5, 3.0]
    traj = plan(q, times, method="spline")
    peer = CubicSpline(times, q, bc_type="clamped")
    ours = traj.sample([3.0])
    for order in range(3):
        np.testing.assert_allclose(ours[order][0], peer(3.0, order), rtol=0, atol=1e-12)


@pytest.mark.parametrize("method", ["cubic", "quintic", "jerk_limited"])
def test_a_given_end_velocity_and_acceleration_are_the_end_state(method):
    q = np.array([[0.0, 0.0], [0.4, -0.3], [1.0, 0.5]])
    velocities = np.array([[0.0, 0.0], [0.2, 0.1], [0.3, -0.4]])
    accelerations = None if method == "cubic" else np.array([[0, 0], [0, 0], [-0.5, 0.8]])
    extra = LIMITS if method == "jerk_limited" else {}
    traj = plan(q, [0.0, 2.0, 4.0], method=method, velocities=velocities,
                accelerations=accelerations, **extra)
    q_end, qd_end, qdd_end = (x[0] for x in traj.sample([traj.duration]))
    np.testing.assert_array_equal(q_end, q[-1])
    np.testing.assert_array_equal(qd_end, velocities[-1])
    if accelerations is not None:
        np.testing.assert_array_equal(qdd_end, accelerations[-1])
    after = traj.sample([traj.duration + 1e-9])
    np.testing.assert_array_equal(after[0][0], q[-1])
    assert not after[1].any() and not after[2].any()


@pytest.mark.parametrize("method", ["linear", "cubic", "spline", "quintic", "lspb",
                                    "jerk_limited"])
def test_each_joint_at_its_own_arrival_then_at_rest(method):
    q = np.array([[0.0, 0.0], [1.0, 0.2]])
    traj = plan(q, None, method=method, synchronize=False, **LIMITS)
    arrivals = traj.knot_times[-1]
    assert arrivals[0] > arrivals[1]
    q_at, qd_at, _ = traj.sample([arrivals[1]])
    assert q_at[0, 1] == 0.2  # the knot exactly
    # Its end velocity as planned: the slope for linear (it jumps to rest after), 0 otherwise.
    assert qd_at[0, 1] == pytest.approx(0.2 / arrivals[1] if method == "linear" else 0.0,
                                        abs=1e-12)
    assert qd_at[0, 0] > 0  # joint 0 still moving
    _, qd_after, qdd_after = traj.sample([arrivals[1] + 1e-9])
    assert qd_after[0, 1] == 0.0 and qdd_after[0, 1] == 0.0


def test_the_brake_ends_at_rest_with_its_deceleration():
    traj = stop([0.0, 1.0], [1.0, -0.5], [2.0, 2.0])
    q, qd, qdd = traj.sample(traj.knot_times[-1])
    np.testing.assert_array_equal(np.diagonal(qd), 0.0)
    np.testing.assert_array_equal(np.diagonal(qdd), [-2.0, 2.0])  # still braking, as planned
    np.testing.assert_allclose(np.diagonal(q), traj.knot_positions[-1], rtol=0, atol=0)
