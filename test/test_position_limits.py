"""Joint position limits between the knots: the hull bounds of a polynomial, and goals whose
trajectory overshoots a limit at a tick of the stream although every knot is inside."""

import numpy as np
import pytest

from trajectory_server.interpolation import plan
from trajectory_server.errors import GoalRejected
from trajectory_server.limits import Limits
from trajectory_server.motion import JointGoal, Motion, Settings, plan_joint_goal
from trajectory_server.polynomial import value_bounds

NAMES = ["a", "b"]
TICK = 1e-3  # s, the stream's period


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5])
def test_value_bounds_hold_every_value_of_the_segment(degree):
    rng = np.random.default_rng(degree)
    coeffs = rng.normal(size=(50, 3, degree + 1)) * 10.0 ** rng.uniform(-2, 2, (50, 3, 1))
    h = rng.uniform(0.01, 3.0, (50, 3))
    lower, upper = value_bounds(coeffs, h)
    x = np.linspace(0.0, 1.0, 2001)
    t = h[..., None] * x                                    # (50, 3, 2001)
    p = sum(coeffs[..., k, None] * t ** k for k in range(degree + 1))
    scale = np.abs(p).max(axis=-1)
    assert np.all(lower <= p.min(axis=-1) + 1e-12 * scale)
    assert np.all(upper >= p.max(axis=-1) - 1e-12 * scale)
    if degree == 1:  # a line's range is its ends: the bounds are exact
        np.testing.assert_allclose(lower, p.min(axis=-1), atol=1e-12 * scale.max())
        np.testing.assert_allclose(upper, p.max(axis=-1), atol=1e-12 * scale.max())


@pytest.mark.parametrize("method", ["cubic", "spline", "quintic"])
def test_a_goal_that_overshoots_a_limit_between_its_knots_is_rejected(method):
    """Joint a goes 0 -> 0.9 -> 0.95 rad in 1 s + 1 s: the heuristic via velocity at 0.9 rad
    carries it past 0.95 rad before it settles. A limit below that peak (but above every
    knot) rejects the goal naming the joint; one above it does not."""
    knots, times = [[0.9, 0.0], [0.95, 0.0]], [1.0, 2.0]
    traj = plan([[0.0, 0.0]] + knots, [0.0] + times, method=method)
    peak = traj.sample(np.arange(0.0, 2.0 + TICK, TICK))[0][:, 0].max()  # at the ticks
    assert peak > 0.96
    goal = JointGoal(NAMES, knots, times)

    def planned(upper):
        limits = Limits(np.full(2, -3.0), np.array([upper, 3.0]), np.full(2, 10.0),
                        np.full(2, 100.0))
        return plan_joint_goal(goal, NAMES, Motion(np.zeros(2)), 0.0, limits,
                               Settings(interpolator=method, on_limit="reject"), TICK)

    with pytest.raises(GoalRejected) as error:
        planned(0.5 * (0.95 + peak))
    assert error.value.reason == "position_limit"
    assert "leaves the limits of joint a" in error.value.detail
    planned(peak + 1e-9)  # the peak tick itself is inside: accepted
    planned(3.0)
