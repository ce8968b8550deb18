"""FollowJointTrajectory, ~/controller_state and ~/query_state over DDS, with an rclpy
ActionClient in the test's process and the node in its own (conftest.py), as MoveIt and
ros2_control tools drive a joint_trajectory_controller."""

import time

import numpy as np
import pytest
from conftest import Harness, start_server, stop_server
from test_node import J1, J2, J3, assert_no_jump, limits, settle

from trajectory_server import control
from trajectory_server.interpolation import plan
from trajectory_server.robot import load_robot

pytestmark = pytest.mark.skipif(control.MISSING is not None, reason=str(control.MISSING))


ALL = [f"panda_joint{i}" for i in range(1, 8)]
PANDA = load_robot("panda")


class ActionHarness:
    """An ActionClient for the server's ~/follow_joint_trajectory beside a Harness."""

    def __init__(self, h, server="/trajectory_server"):
        from rclpy.action import ActionClient
        self.h = h
        self.client = ActionClient(h.node, control.FollowJointTrajectory,
                                   f"{server}/follow_joint_trajectory")
        assert self.client.wait_for_server(timeout_sec=20)
        self.feedback = []

    def send(self, trajectory, **fields):
        """Send a goal; (goal handle, result future)."""
        goal = control.FollowJointTrajectory.Goal(trajectory=trajectory, **fields)
        future = self.client.send_goal_async(goal, feedback_callback=self.feedback.append)
        assert self.h.spin_until(future.done, 20)
        handle = future.result()
        assert handle.accepted
        return handle, handle.get_result_async()

    def result(self, future, timeout=30):
        assert self.h.spin_until(future.done, timeout), "no result"
        return future.result()


@pytest.fixture
def action(harness):
    return ActionHarness(harness)


def moveit_goal(h, start, target, duration=2.0, count=20, offset=0.0):
    """As MoveIt sends them: p, v, a at every point, the first the current state (+ offset),
    from a time-parametrized quintic of the whole move."""
    start, target = np.asarray(start), np.asarray(target)
    times = np.linspace(0.0, duration, count)
    s = times / duration
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    ds = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    dds = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    q = start + np.outer(shape, target - start)
    q[0] += offset
    v, a = np.outer(ds, target - start), np.outer(dds, target - start)
    return h.goal(ALL, q, times, velocities=v, accelerations=a)


def away(q, span):
    """A target `span` rad from q, toward the other side of 0 (so that goals one after another
    stay inside the joint limits)."""
    return q - span if q > 0 else q + span


def codes():
    return control.FollowJointTrajectory.Result


def test_a_goal_succeeds_with_feedback(harness, action):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    target = PANDA.home + np.array([0.3, -0.2, 0.1, 0.2, 0.0, 0.1, 0.0])
    handle, future = action.send(h.goal(ALL, [target], [2.0]))
    result = action.result(future)
    assert result.status == 4  # GoalStatus.STATUS_SUCCEEDED
    assert result.result.error_code == codes().SUCCESSFUL, result.result.error_string
    assert len(action.feedback) >= 10  # 20 Hz over 2 s
    feedback = action.feedback[-1].feedback
    assert list(feedback.joint_names) == ALL
    np.testing.assert_allclose(feedback.error.positions, 0.0, atol=1e-12)  # no robot feedback
    h.spin(0.1)
    np.testing.assert_allclose(h.last_state()[0], target, atol=1e-9)


@pytest.mark.parametrize("goal, code, reason", [
    (dict(joints=["elbow"], positions=[[0.1]], times=[1.0]), "INVALID_JOINTS", "unknown_joint"),
    (dict(joints=[J1], positions=[[0.1]], times=[1.0], stamp=-10.0), "OLD_HEADER_TIMESTAMP",
     "ends_in_past"),
    (dict(joints=["panda_joint4"], positions=[[0.0]], times=[1.0]), "INVALID_GOAL",
     "position_limit"),
    (dict(joints=[J1], positions=[[float("nan")]], times=[1.0]), "INVALID_GOAL", "not_finite"),
])
def test_rejections_carry_error_code_and_reason(harness, action, goal, code, reason):
    h = harness
    stamp = goal.pop("stamp", None)
    msg = h.goal(stamp=None if stamp is None else time.time() + stamp, **goal)
    _, future = action.send(msg)
    result = action.result(future)
    assert result.status == 6  # ABORTED
    assert result.result.error_code == getattr(codes(), code)
    assert result.result.error_string.startswith(reason), result.result.error_string


def test_cancel_brakes_within_the_limits_and_ends_canceled(harness, action):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    handle, future = action.send(h.goal([J1], [[away(q0[0], 1.5)]], [3.0]))
    h.spin(1.0)
    cancel = handle.cancel_goal_async()
    assert h.spin_until(cancel.done, 10)
    result = action.result(future)
    assert result.status == 5  # CANCELED
    assert h.spin_until(lambda: np.all(h.last_state()[1] == 0), 10)
    assert abs(h.last_state()[0][0] - away(q0[0], 1.5)) > 0.05  # it stopped short
    v_max, a_max = limits(h)
    t, q, qd = h.arrays(origin_ns=h.setpoints[0][0])
    assert_no_jump(t, q, qd, v_max, a_max)


def test_a_topic_goal_preempts_an_action_goal(harness, action):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    _, future = action.send(h.goal([J1], [[away(q0[0], 1.0)]], [3.0]))
    h.spin(0.5)
    tag, final = h.send(h.goal([J2], [[q0[1] + 0.1]], [1.0]))
    assert final["event"] == "succeeded"
    result = action.result(future)
    assert result.status == 6  # ABORTED
    assert result.result.error_string.startswith("preempted")
    assert f"goal {final['goal_id']}" in result.result.error_string


def test_two_clients_each_get_their_result(ros, harness, action):
    h = harness
    settle(h)
    other = Harness(ros)
    try:
        second = ActionHarness(other)
        q0, _ = h.last_state()
        _, first_future = action.send(h.goal([J1], [[away(q0[0], 0.8)]], [3.0]))
        h.spin(0.3)
        _, second_future = second.send(h.goal([J3], [[q0[2] + 0.2]], [1.0]))
        second_result = second.result(second_future)
        first_result = action.result(first_future)
        assert second_result.result.error_code == codes().SUCCESSFUL
        assert first_result.status == 6 and "preempted" in first_result.result.error_string
    finally:
        other.destroy()


@pytest.mark.parametrize("interpolator", ["auto", "cubic", "quintic", "spline"])
def test_a_moveit_style_goal_succeeds(harness, action, interpolator):
    h = harness
    settle(h)
    h.set_parameters(interpolator=interpolator)
    try:
        q0, _ = h.last_state()
        target = PANDA.home + np.array([0.4, -0.3, 0.2, 0.3, -0.2, 0.3, 0.1])
        if np.abs(q0 - target).max() < 0.1:
            target = PANDA.home
        _, future = action.send(moveit_goal(h, q0, target, offset=0.005))
        result = action.result(future)
        assert result.result.error_code == codes().SUCCESSFUL, result.result.error_string
        h.spin(0.1)
        np.testing.assert_allclose(h.last_state()[0], target, atol=1e-9)
        v_max, a_max = limits(h)
        t, q, qd = h.arrays(origin_ns=h.plan_start_ns(), since=-0.1)
        assert_no_jump(t, q, qd, v_max, a_max)
    finally:
        h.set_parameters(interpolator="quintic")


@pytest.mark.parametrize("interpolator", ["lspb", "linear"])
def test_lspb_and_linear_refuse_knot_velocities(harness, action, interpolator):
    h = harness
    settle(h)
    h.set_parameters(interpolator=interpolator)
    try:
        q0, _ = h.last_state()
        _, future = action.send(moveit_goal(h, q0, q0 + 0.1))
        result = action.result(future)
        assert result.result.error_code == codes().INVALID_GOAL
        assert "velocities" in result.result.error_string
    finally:
        h.set_parameters(interpolator="quintic")


def test_controller_state_and_query_state_show_the_plan(harness):
    h = harness
    settle(h)
    states = []
    h.node.create_subscription(control.JointTrajectoryControllerState,
                               "/trajectory_server/controller_state", states.append, 10)
    query = h.node.create_client(control.QueryTrajectoryState, "/trajectory_server/query_state")
    q0, _ = h.last_state()
    tag = h.client.publish(h.goal([J1], [[away(q0[0], 0.5)]], [2.0]))
    assert h.accepted(tag)["event"] == "accepted"
    h.spin(1.0)
    assert len(states) >= 20  # 50 Hz
    msg = states[-1]
    assert list(msg.joint_names) == ALL
    np.testing.assert_allclose(msg.error.positions, 0.0, atol=1e-12)
    start_ns = h.plan_start_ns()
    v_max, a_max = limits(h)
    expected = plan(np.array([[q0[0]], [away(q0[0], 0.5)]]), [0, 2.0], method="quintic",
                    max_velocity=v_max[:1], max_acceleration=a_max[:1])
    from builtin_interfaces.msg import Time
    at_ns = start_ns + 700_000_000
    request = control.QueryTrajectoryState.Request(
        time=Time(sec=at_ns // 10**9, nanosec=at_ns % 10**9))
    reply = h.call(query, request)
    assert reply.success and list(reply.name) == ALL
    q, qd, qdd = expected.sample([0.7])
    assert reply.position[0] == pytest.approx(q[0, 0], abs=1e-9)
    assert reply.velocity[0] == pytest.approx(qd[0, 0], abs=1e-9)
    assert reply.acceleration[0] == pytest.approx(qdd[0, 0], abs=1e-9)
    assert h.client.final_status(tag, 10)["event"] == "succeeded"


def test_an_empty_trajectory_stops_what_runs(harness):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    running = h.client.publish(h.goal([J1], [[away(q0[0], 1.5)]], [3.0]))
    assert h.accepted(running)["event"] == "accepted"
    h.spin(1.0)
    tag, final = h.send(h.goal([J1], []))
    assert final["event"] == "succeeded", h.client.events(tag)
    assert h.client.final_status(running, 5)["event"] == "canceled"
    assert h.spin_until(lambda: np.all(h.last_state()[1] == 0), 10)
    v_max, a_max = limits(h)
    assert_no_jump(*h.arrays(origin_ns=h.setpoints[0][0]), v_max, a_max)


# --- robot feedback --------------------------------------------------------------------------

def start_sim_robot(initial, lag=0.02, stall_after=None, server="/fb", topic="/joint_states"):
    import subprocess
    import sys
    args = [sys.executable, "-m", "trajectory_server", "sim-robot", "--server", server,
            "--joints", ",".join(ALL), "--initial", ",".join(f"{x:.17g}" for x in initial),
            "--lag", str(lag), "--topic", topic]
    if stall_after is not None:
        args += ["--stall-after", str(stall_after)]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def feedback_server():
    from trajectory_server.robot import load_robot
    home = load_robot("panda").home
    measured = home + np.array([0.5, 0.2, -0.3, 0.3, 0.2, -0.2, 0.4])  # far from home
    robot = start_sim_robot(measured, lag=0.02)
    # max_tracking_error well above the 20 ms lag (~0.02 rad here): a loaded machine can hold
    # the simulated robot's process back for a few hundred ms (the stall test trips it on purpose)
    server = start_server("fb", joint_states_topic="/joint_states", max_tracking_error=1.0)
    yield server, robot, measured
    robot.terminate()
    robot.wait()
    stop_server(server)


def test_feedback_starts_from_the_measured_state_and_trips_tolerances(ros, feedback_server):
    server, robot, measured = feedback_server
    h = Harness(ros, server="/fb")
    try:
        h.wait_ready()
        # The first setpoint is the measured state, not initial_positions: no jump.
        np.testing.assert_allclose(h.setpoints[0][1], measured, atol=1e-9)
        action = ActionHarness(h, server="/fb")
        q0, _ = h.last_state()
        tolerance = control.JointTolerance(name=J1, position=1e-4)
        # A 20 ms lag at speed is more than 1e-4 rad behind: the path tolerance trips.
        _, future = action.send(h.goal([J1], [[away(q0[0], 1.0)]], [2.0]),
                                path_tolerance=[tolerance])
        result = action.result(future)
        assert result.result.error_code == codes().PATH_TOLERANCE_VIOLATED, \
            result.result.error_string
        assert J1 in result.result.error_string
        assert h.spin_until(lambda: np.all(h.last_state()[1] == 0), 10)
        v_max, a_max = limits(h)
        assert_no_jump(*h.arrays(origin_ns=h.setpoints[0][0]), v_max, a_max)
        # Loose tolerances hold: the goal succeeds once the robot has settled at the end.
        q0, _ = h.last_state()
        loose = control.JointTolerance(name=J1, position=0.5)
        _, future = action.send(h.goal([J1], [[away(q0[0], 0.5)]], [1.5]), path_tolerance=[loose],
                                goal_tolerance=[control.JointTolerance(name=J1, position=1e-3)])
        result = action.result(future)
        assert result.result.error_code == codes().SUCCESSFUL, result.result.error_string
    finally:
        h.destroy()


@pytest.fixture(scope="module")
def stalled_server():
    """A robot that stops following 2 s after the stream starts, and a node that watches it."""
    robot = start_sim_robot(PANDA.home, stall_after=2.0, server="/stall", topic="/stall_states")
    server = start_server("stall", joint_states_topic="/stall_states", max_tracking_error=0.2)
    yield server
    robot.terminate()
    robot.wait()
    stop_server(server)


def test_a_stalled_robot_trips_the_goal_time_and_the_tracking_error(ros, stalled_server):
    h = Harness(ros, server="/stall")
    try:
        h.wait_ready()
        h.spin(2.5)  # the robot has stalled
        action = ActionHarness(h, server="/stall")
        q0, _ = h.last_state()
        # 0.1 rad short of the goal at its end (inside max_tracking_error 0.2): the goal
        # tolerance fails goal_time_tolerance after the end.
        goal_tolerance = [control.JointTolerance(name=J1, position=0.01)]
        from builtin_interfaces.msg import Duration
        began = time.monotonic()
        _, future = action.send(h.goal([J1], [[away(q0[0], 0.1)]], [1.0]),
                                goal_tolerance=goal_tolerance,
                                goal_time_tolerance=Duration(sec=0, nanosec=500_000_000))
        result = action.result(future)
        assert result.result.error_code == codes().GOAL_TOLERANCE_VIOLATED, \
            result.result.error_string
        assert J1 in result.result.error_string
        assert time.monotonic() - began >= 1.5  # the end (1 s) and the goal time (0.5 s)
        # 0.5 rad on the topic: the setpoint runs away from the stalled robot, the goal is
        # aborted (tracking_error) and the joints brake within their limits.
        q0, _ = h.last_state()
        tag, final = h.send(h.goal([J1], [[away(q0[0], 0.5)]], [1.0]))
        assert final["event"] == "aborted" and final["reason"] == "tracking_error", final
        assert h.spin_until(lambda: np.all(h.last_state()[1] == 0), 10)
        v_max, a_max = limits(h)
        assert_no_jump(*h.arrays(origin_ns=h.setpoints[0][0]), v_max, a_max)
    finally:
        h.destroy()
