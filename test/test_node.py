"""The node over real DDS: node and test in separate processes (see conftest.py)."""

import time

import numpy as np
import pytest

from trajectory_server.interpolation import plan
from trajectory_server.robot import load_robot

PANDA = load_robot("panda")
J1, J2, J3 = "panda_joint1", "panda_joint2", "panda_joint3"
RATE = 100.0


def limits(h):
    v, a = h.get_parameters("max_velocity", "max_acceleration")
    return np.array(v), np.array(a)


def assert_no_jump(t, q, qd, v_max, a_max, velocity=True):
    """Each step within max_velocity (and velocity steps within max_acceleration) times the time
    between the two setpoints: one period, or more where ticks were missed."""
    dt = np.diff(t)[:, None]
    step = np.abs(np.diff(q, axis=0)) / dt
    assert np.all(step <= v_max * (1 + 1e-6) + 1e-9 / dt), step.max(axis=0) / v_max
    if velocity:
        change = np.abs(np.diff(qd, axis=0)) / dt
        i, k = np.unravel_index(np.argmax(change / a_max), change.shape)
        around = slice(max(i - 3, 0), i + 4)
        assert np.all(change <= a_max * (1 + 1e-6) + 1e-9 / dt), (
            f"joint {k}: velocity step {change[i, k] / a_max[k]:.3f} x max_acceleration*dt at "
            f"t = {t[i]:.3f} s; t {t[around]}, q {q[around, k]}, qd {qd[around, k]}")


def settle(h):
    """Wait until the arm is at rest (cancel what runs)."""
    h.cancel()
    assert h.spin_until(lambda: np.all(h.last_state()[1] == 0), 20)
    h.spin(0.05)


def test_setpoints_equal_the_plan(harness):
    h = harness
    settle(h)
    start_q, _ = h.last_state()
    tag, final = h.send(h.goal([J2, J1], [[-0.5, 0.3], [-0.6, 0.1]], [1.0, 2.0]))
    assert final["event"] == "succeeded", h.client.events(tag)
    accepted = next(s for s in h.client.events(tag) if s["event"] == "accepted")
    assert accepted["interpolator"] == "quintic" and float(accepted["duration"]) == 2.0
    plan_msg = h.plans[-1]
    v_max, a_max = limits(h)
    idx = [1, 0]
    expected = plan(np.array([start_q[idx], [-0.5, 0.3], [-0.6, 0.1]]), [0, 1, 2],
                    method="quintic", max_velocity=v_max[idx], max_acceleration=a_max[idx])
    t, q, qd = h.arrays(origin_ns=h.plan_start_ns(), since=-0.5)
    eq, eqd, _ = expected.sample(t)
    before = t < 0
    np.testing.assert_allclose(q[before], np.tile(start_q, (before.sum(), 1)), atol=1e-12)
    np.testing.assert_allclose(q[:, idx], np.where(before[:, None], start_q[idx], eq), atol=1e-9)
    np.testing.assert_allclose(qd[~before][:, idx], eqd[~before], atol=1e-9)
    others = [2, 3, 4, 5, 6]
    np.testing.assert_allclose(q[:, others], np.tile(start_q[others], (len(q), 1)), atol=0)
    assert len(t[(t >= 0) & (t <= 2)]) >= 150  # the stream went on through the goal
    # points[0] is the start state, the last point the goal at rest.
    assert plan_msg.points[0].time_from_start.sec == 0
    np.testing.assert_allclose(plan_msg.points[0].positions, start_q, atol=1e-12)
    np.testing.assert_allclose(np.array(plan_msg.points[-1].positions)[idx], [-0.6, 0.1])


def test_scheduled_start_holds_until_the_stamp(harness):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    begin = time.time() + 1.0
    tag = h.client.publish(h.goal([J3], [[0.2]], [0.5], stamp=begin))
    assert h.accepted(tag)["event"] == "accepted"
    assert h.client.final_status(tag, 10)["event"] == "succeeded"
    h.spin(0.1)  # the last setpoints may arrive after the status (another topic)
    t, q, _ = h.arrays(origin_ns=round(begin * 1e9), since=-0.8)
    moving = np.flatnonzero(np.abs(q[:, 2] - q0[2]) > 1e-12)
    assert t[0] < -0.5 and t[moving[0]] > 0  # it held until the stamp, then moved
    assert t[moving[0]] <= 2 / RATE
    assert q[-1, 2] == pytest.approx(0.2, abs=1e-12)


def test_joints_left_out_brake_to_rest_when_moving(harness):
    h = harness
    settle(h)
    v_max, a_max = limits(h)
    first = h.client.publish(h.goal([J1, J2], [[1.2, 0.3]]))
    assert h.accepted(first)["event"] == "accepted"
    h.spin(0.5)
    moving, _ = h.last_state()
    second = h.client.publish(h.goal([J3], [[0.3]], [1.5]))
    assert h.client.final_status(second, 10)["event"] == "succeeded"
    h.spin(0.1)
    t, q, qd = h.arrays(origin_ns=h.setpoints[0][0])
    assert_no_jump(t, q, qd, v_max, a_max)
    assert np.all(qd[-1] == 0) and q[-1, 2] == pytest.approx(0.3, abs=1e-12)
    assert 0 < abs(q[-1, 0] - moving[0]) < 0.5  # joint 1 stopped, short of its old goal
    assert abs(q[-1, 0] - 1.2) > 1e-3


def test_timing_from_the_limits(harness):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    tag, final = h.send(h.goal([J1, J2], [[0.8, -0.3]]))
    assert final["event"] == "succeeded"
    accepted = next(s for s in h.client.events(tag) if s["event"] == "accepted")
    v_max, a_max = limits(h)
    expected = plan(np.array([q0[:2], [0.8, -0.3]]), None, method="quintic",
                    max_velocity=v_max[:2], max_acceleration=a_max[:2])
    assert float(accepted["duration"]) == pytest.approx(expected.duration, rel=1e-9)


def test_interpolator_parameter_applies_to_the_next_goal(harness):
    h = harness
    settle(h)
    results = h.set_parameters(interpolator="linear")
    assert results[0].successful
    try:
        tag, final = h.send(h.goal([J1], [[0.3], [0.5]], [1.0, 2.0]))
        assert final["event"] == "succeeded"
        assert h.accepted(tag)["interpolator"] == "linear"
        t, _, qd = h.arrays(origin_ns=h.plan_start_ns(), since=0)
        inside = (t > 0.05) & (t < 0.95)
        assert np.ptp(qd[inside, 0]) < 1e-12  # a straight line: constant velocity
        for bad in (dict(interpolator="bezier"), dict(velocity_scaling=1.5),
                    dict(max_velocity=[1.0, 2.0]), dict(rate_hz=50.0), dict(on_limit="clip")):
            result = h.set_parameters(**bad)[0]
            assert not result.successful and list(bad)[0] in result.reason
    finally:
        h.set_parameters(interpolator="quintic")


def test_cancel_brakes_within_the_acceleration_limit(harness):
    h = harness
    settle(h)
    assert not h.cancel().success  # nothing running
    q0, _ = h.last_state()
    target = -1.5 if q0[0] > 0 else 1.5  # >= 1.5 rad away: over 1.2 s long, from the limits
    tag = h.client.publish(h.goal([J1], [[target]]))
    assert h.accepted(tag)["event"] == "accepted"
    h.spin(0.6)
    reply = h.cancel()
    assert reply.success
    assert h.client.final_status(tag, 5)["event"] == "canceled"
    assert h.spin_until(lambda: h.last_state()[1][0] == 0, 10)
    h.spin(0.3)
    v_max, a_max = limits(h)
    t, q, qd = h.arrays(origin_ns=h.setpoints[0][0])
    assert_no_jump(t, q, qd, v_max, a_max)
    assert abs(q[-1, 0] - target) > 1e-3  # it stopped short of the goal
    assert np.all(q[-10:, 0] == q[-1, 0])  # and holds


@pytest.mark.parametrize("method", ["quintic", "cubic", "spline", "lspb", "linear"])
def test_preemption_at_speed_has_no_jump(harness, method):
    h = harness
    settle(h)
    assert h.set_parameters(interpolator=method)[0].successful
    try:
        v_max, a_max = limits(h)
        first = h.client.publish(h.goal([J1, J2], [[1.8, 0.8]]))
        assert h.accepted(first)["event"] == "accepted"
        h.spin(0.9)  # mid-motion, near full speed
        second = h.client.publish(h.goal([J1, J2], [[-0.5, -0.6]]))
        assert h.client.final_status(first, 5)["event"] == "preempted"
        assert h.client.final_status(second, 30)["event"] == "succeeded"
        t, q, qd = h.arrays(origin_ns=h.setpoints[0][0])
        assert np.all(np.diff(t) > 0)
        assert_no_jump(t, q, qd, v_max, a_max, velocity=method != "linear")
        assert np.abs(qd[:, 0]).max() > 0.5 * v_max[0]  # it really was at speed
    finally:
        h.set_parameters(interpolator="quintic")


def test_a_storm_of_goals_stays_continuous(harness):
    h = harness
    settle(h)
    v_max, a_max = limits(h)
    rng = np.random.default_rng(3)
    tags = []
    for _ in range(100):
        target = rng.uniform(-1.0, 1.0, 2) + [0, -0.8]
        tags.append(h.client.publish(h.goal([J1, J2], [target])))
        h.spin(0.05)
    assert h.client.final_status(tags[-1], 30)["event"] == "succeeded"
    finals = [h.client.final_status(tag, 1) for tag in tags]
    assert all(f is not None for f in finals)
    assert sum(f["event"] == "preempted" for f in finals) >= 90
    t, q, qd = h.arrays(origin_ns=h.setpoints[0][0])
    assert_no_jump(t, q, qd, v_max, a_max)


BAD_GOALS = [
    ("positions_length", dict(joints=[J1, J2], positions=[[0.1]])),
    ("velocities_length", dict(joints=[J1], positions=[[0.1]], times=[1.0],
                               velocities=[[0.0, 0.0]])),
    ("accelerations_length", dict(joints=[J1], positions=[[0.1]], times=[1.0],
                                  accelerations=[[0.0, 0.0, 0.0]])),
    ("unknown_joint", dict(joints=["elbow"], positions=[[0.1]])),
    ("duplicate_joint", dict(joints=[J1, J1], positions=[[0.1, 0.1]])),
    ("empty_joint_names", dict(joints=[], positions=[[]])),
    ("not_finite", dict(joints=[J1], positions=[[float("nan")]])),
    ("not_finite", dict(joints=[J1], positions=[[float("inf")]], times=[1.0])),
    ("time_not_increasing", dict(joints=[J1], positions=[[0.1], [0.2]], times=[1.0, 1.0])),
    ("negative_time", dict(joints=[J1], positions=[[0.1], [0.2]], times=[-1.0, 1.0])),
    ("start_mismatch", dict(joints=[J1], positions=[[0.9], [0.2]], times=[0.0, 1.0])),
    ("position_limit", dict(joints=[J4 := "panda_joint4"], positions=[[0.0]])),
    ("velocity_limit", None),  # needs on_limit=reject, below
    ("infeasible_blend", None),  # needs lspb with a small blend acceleration, below
    ("too_many_points", None),  # needs max_points, below
    ("ends_in_past", dict(joints=[J1], positions=[[0.1]], times=[1.0], stamp_offset=-10.0)),
]


def test_every_bad_goal_is_rejected_and_harmless(harness):
    h = harness
    settle(h)
    running = h.client.publish(h.goal([J3], [[0.4], [-0.4]], [3.0, 6.0]))
    assert h.accepted(running)["event"] == "accepted"
    count = len(h.setpoints)

    def rejected(reason, **goal):
        offset = goal.pop("stamp_offset", None)
        msg = h.goal(goal["joints"], goal["positions"], goal.get("times"),
                     stamp=None if offset is None else time.time() + offset,
                     velocities=goal.get("velocities"), accelerations=goal.get("accelerations"))
        tag, final = h.send(msg, timeout=10)
        assert final is not None and final["event"] == "rejected", (reason, final)
        assert final["reason"] == reason, (reason, final)
        assert final["detail"] and final["level"] == 2
        return final

    for reason, goal in BAD_GOALS:
        if goal is not None:
            rejected(reason, **goal)
    assert "panda_joint4" in rejected("position_limit", joints=[J4], positions=[[0.0]])["detail"]
    try:
        h.set_parameters(on_limit="reject")
        detail = rejected("velocity_limit", joints=[J1], positions=[[2.0]], times=[0.1])["detail"]
        assert J1 in detail and "limit" in detail
        h.set_parameters(on_limit="scale", interpolator="lspb", blend_acceleration=[0.01])
        rejected("infeasible_blend", joints=[J1], positions=[[0.5]], times=[1.0])
        h.set_parameters(interpolator="quintic", blend_acceleration=0.0, max_points=2)
        rejected("too_many_points", joints=[J1], positions=[[0.1], [0.2], [0.3]],
                 times=[1.0, 2.0, 3.0])
    finally:
        h.set_parameters(on_limit="scale", interpolator="quintic", max_points=10_000)
    # The running goal was untouched and the stream never stopped.
    assert h.client.final_status(running, 15)["event"] == "succeeded"
    stamps, _, _ = h.arrays()
    assert len(h.setpoints) > count + 300
    assert np.all(np.diff(stamps) > 0)


def test_the_stream_keeps_to_the_grid_without_drift(harness):
    h = harness
    h.spin(1.2)

    def missed():
        return int([s for s in h.client.statuses if s["event"] == "state"][-1]["missed_ticks"])

    missed_before, first = missed(), len(h.setpoints)
    h.spin(10.0)
    rows = h.setpoints[first:]
    h.spin(1.2)  # the next state status
    missed_after = missed()
    stamps = np.array([(r[0] - rows[0][0]) * 1e-9 for r in rows])
    received = np.array([r[3] for r in rows])
    k = stamps * RATE
    np.testing.assert_allclose(k, np.round(k), atol=1e-4)  # every stamp on start + k/rate
    k = np.round(k)
    assert np.all(np.diff(k) >= 1)  # strictly increasing: no repeat, no late burst
    ticks = k[-1] + 1  # setpoints sent plus ticks missed over the span
    assert ticks - len(stamps) <= missed_after - missed_before  # every gap is a counted miss
    # ~10 s: the ticks keep pace with the clock (1000 +- 1 per 10 s), with no drift.
    span = received[-1] - received[0]
    assert abs(ticks - 1 - span * RATE) <= 0.2 * RATE
    assert 9.5 * RATE <= ticks <= 10.5 * RATE + 1
