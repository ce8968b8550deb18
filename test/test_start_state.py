"""Planning from a moving start state (preemption) and braking to rest."""

import numpy as np
import pytest

from trajectory_server.interpolation import TrajectoryError, plan, stop
from trajectory_server.motion import Motion, Part

V_MAX = np.array([1.0, 1.5])
A_MAX = np.array([2.0, 3.0])


def running_state(t):
    """The state of a running trajectory at time t: somewhere mid-motion, at speed."""
    first = plan([[0.0, 0.0], [2.0, -3.0]], None, method="quintic", max_velocity=V_MAX,
                 max_acceleration=A_MAX)
    return (x[0] for x in first.sample([t * first.duration]))


@pytest.mark.parametrize("method", ["cubic", "spline", "quintic", "lspb"])
@pytest.mark.parametrize("phase", [0.2, 0.5, 0.8])
@pytest.mark.parametrize("timed", [True, False])
def test_plan_continues_the_state_it_starts_from(method, phase, timed):
    q0, v0, a0 = running_state(phase)
    offsets = np.array([[-0.5, 0.4], [0.3, 0.6]])
    if not timed:  # from the limits the first knot must lie ahead, with room to arrive
        offsets = np.sign(v0) * [[0.8, 1.0], [0.3, 0.6]]  # monotonically (test_moving_starts)
    goal = q0 + offsets
    knots = np.vstack([q0, goal])
    traj = plan(knots, [0, 1.5, 3.0] if timed else None, method=method, max_velocity=V_MAX,
                max_acceleration=A_MAX, start_velocity=v0,
                start_acceleration=a0 if method == "quintic" else None)
    q, qd, qdd = traj.sample([0.0])
    np.testing.assert_allclose(q[0], q0, atol=1e-12)
    np.testing.assert_allclose(qd[0], v0, atol=1e-12)
    if method == "quintic":
        np.testing.assert_allclose(qdd[0], a0, atol=1e-12)
    t = np.linspace(0, traj.duration, 100001)
    qs, qd, qdd = traj.sample(t)
    assert np.all(np.abs(qd).max(axis=0) <= V_MAX * (1 + 1e-9))
    assert np.all(np.abs(qdd).max(axis=0) <= A_MAX * (1 + 1e-9))
    np.testing.assert_allclose(qs[-1], goal[-1], atol=1e-9)
    # The stream steps at 1 kHz stay inside the position and velocity bounds.
    dt = t[1] - t[0]
    assert np.all(np.abs(np.diff(qs, axis=0)).max(axis=0) <= V_MAX * dt + 1e-9)


def test_stretch_from_a_start_state_is_the_smallest_that_fits():
    q0, v0, a0 = running_state(0.5)
    knots = np.vstack([q0, q0 + [0.2, -0.1]])
    traj = plan(knots, [0, 0.2], method="quintic", max_velocity=V_MAX, max_acceleration=A_MAX,
                start_velocity=v0, start_acceleration=a0)
    assert traj.time_scale > 1
    longer = 0.2 * traj.time_scale * (1 + 1e-6)
    plan(knots, [0, longer], method="quintic", max_velocity=V_MAX, max_acceleration=A_MAX,
         start_velocity=v0, start_acceleration=a0, on_limit="reject")
    with pytest.raises(TrajectoryError):
        plan(knots, [0, 0.2 * traj.time_scale * (1 - 1e-6)], method="quintic",
             max_velocity=V_MAX, max_acceleration=A_MAX, start_velocity=v0,
             start_acceleration=a0, on_limit="reject")


def test_no_plan_from_full_speed_accelerating_outward():
    with pytest.raises(TrajectoryError) as error:
        plan([[0.0], [1.0]], None, method="quintic", max_velocity=1.0, max_acceleration=2.0,
             start_velocity=[1.0], start_acceleration=[2.0])
    assert error.value.reason == "start_state"


def test_lspb_first_blend_starts_from_the_current_velocity():
    for knots in ([[0.0], [2.0]], [[0.0], [2.0], [1.0]]):
        traj = plan(knots, [0, 2, 4][:len(knots)], method="lspb", blend_acceleration=4.0,
                    start_velocity=[-0.5])
        t = np.linspace(0, traj.duration, 40001)
        q, qd, qdd = traj.sample(t)
        assert qd[0, 0] == pytest.approx(-0.5)
        assert q[-1, 0] == pytest.approx(knots[-1][0], abs=1e-9)
        assert np.all(np.abs(qdd) <= 4.0 + 1e-9)
        assert np.abs(np.diff(qd[:, 0])).max() <= 4.0 * (t[1] - t[0]) + 1e-9  # C1


def test_stop_brakes_at_the_acceleration_limit_and_holds():
    q0, v0 = np.array([0.1, -0.2, 0.3]), np.array([0.8, -1.2, 0.0])
    a_max = np.array([2.0, 3.0, 1.0])
    brake = stop(q0, v0, a_max)
    np.testing.assert_allclose(brake.knot_times[-1], np.abs(v0) / a_max)
    t = np.linspace(0, brake.duration + 0.5, 20001)
    q, qd, qdd = brake.sample(t)
    np.testing.assert_allclose(qd[0], v0)
    np.testing.assert_allclose(q[-1], q0 + v0 * np.abs(v0) / (2 * a_max))
    assert np.all(np.abs(qdd) <= a_max + 1e-12)
    assert np.all(np.diff(np.abs(qd), axis=0) <= 1e-12)  # speed only falls
    assert np.all(qd[-1] == 0)


def test_a_motion_moved_in_time_is_the_same_motion_later():
    """Motion.moved: what a plan made for one tick looks like when it starts on a later one (the
    node does this for goals from rest)."""
    q0 = np.array([0.1, -0.4, 0.7])
    first = plan(np.array([q0, [0.5, -0.2, 0.3]]), [0.0, 1.2], method="quintic")
    second = plan(np.array([[0.5], [0.9]]), [0.0, 0.8], method="cubic")
    motion = Motion(q0, (Part(2.0, np.arange(3), first), Part(3.5, np.array([0]), second)))
    moved = motion.moved(2.0, 2.75)
    assert [p.start for p in moved.parts] == [2.75, 4.25]
    assert moved.end == pytest.approx(motion.end + 0.75, abs=1e-12)
    for t in np.linspace(1.0, 6.0, 101):
        for before, after in zip(motion.sample(t), moved.sample(t + 0.75)):
            np.testing.assert_allclose(after, before, atol=1e-12)


def test_an_lspb_blend_that_does_not_fit_from_a_moving_start_names_the_acceleration_that_does():
    """The rejection's minimum acceleration is searched from the same start velocity as the
    plan's blends (it used to be searched from rest, where every acceleration fits, and the
    search halved forever)."""
    q, times, v0 = [[0.4777], [0.7180]], [0.0, 1.5639], [0.7842]
    common = dict(method="lspb", max_acceleration=10.0, start_velocity=v0, on_limit="reject")
    with pytest.raises(TrajectoryError) as error:
        plan(q, times, blend_acceleration=1.5, **common)
    assert error.value.reason == "infeasible_blend" and error.value.joint == 0
    needed = error.value.limit
    assert 1.5 < needed < 10.0
    traj = plan(q, times, blend_acceleration=needed * (1 + 1e-8), **common)
    position, velocity, _ = traj.sample([0.0, 1.5639])
    assert position[:, 0] == pytest.approx([0.4777, 0.7180], abs=1e-12)
    assert velocity[:, 0] == pytest.approx([0.7842, 0.0], abs=1e-12)
    with pytest.raises(TrajectoryError, match="blend"):
        plan(q, times, blend_acceleration=needed * (1 - 1e-6), **common)
