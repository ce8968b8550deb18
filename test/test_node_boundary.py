"""The node's boundary over DDS, tried as a hostile user would: a storm of goals, hundreds of
hostile goals while a goal runs, and the executor answering while a long goal is planned. Node
and test in separate processes (conftest.py)."""

import time

import numpy as np
from test_node import assert_no_jump, limits, settle
from test_node_cartesian import line_goal

from trajectory_server.cartesian import tip_pose
from trajectory_server.client import FINAL_EVENTS
from trajectory_server.errors import REASONS
from trajectory_server.interpolation import plan
from trajectory_server.messages import duration_message, stamp_ns
from trajectory_server.robot import load_robot

PANDA = load_robot("panda")
J1, J2, J3 = "panda_joint1", "panda_joint2", "panda_joint3"
EDGES = [float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 1e30, -1e30, 1e10, 1e6]


def rss_bytes(pid):
    with open(f"/proc/{pid}/status") as status:
        line = next(line for line in status if line.startswith("VmRSS:"))
    return int(line.split()[1]) * 1024


def test_a_storm_of_1000_goals_gets_1000_answers(harness):
    """As fast as one publisher can send: every goal numbered and answered with its tag."""
    h = harness
    settle(h)
    rng = np.random.default_rng(10)
    tags = [h.client.publish(h.goal([J1], [[float(x)]])) for x in rng.uniform(-0.5, 0.5, 1000)]
    final, wanted, seen = {}, set(tags), [0]

    def answered():
        for s in h.client.statuses[seen[0]:]:
            if s.get("client_tag") in wanted and s["event"] in FINAL_EVENTS:
                final.setdefault(s["client_tag"], []).append(s)
        seen[0] = len(h.client.statuses)
        return len(final) == len(tags)

    def numbered():
        ids = [int(s["goal_id"]) for s in h.client.statuses if s.get("client_tag") in wanted]
        return f"{len(ids)} statuses, goal ids {min(ids, default=0)}..{max(ids, default=0)}"

    assert h.spin_until(answered, 120), (f"{len(tags) - len(final)} goals got no final status; "
                                         f"{numbered()}")
    events = [s for s in h.client.statuses if s.get("client_tag") in tags]
    assert all(len(v) == 1 for v in final.values())
    ids = {s["goal_id"] for s in events}
    assert len(ids) == 1000  # each numbered once, the same number in each of its statuses
    outcomes = {tag: v[0]["event"] for tag, v in final.items()}
    assert outcomes[tags[-1]] == "succeeded"
    assert set(outcomes.values()) <= {"preempted", "succeeded"}
    superseded = [v[0] for v in final.values() if "superseded" in v[0]["message"]]
    assert all(s["goal_id"] for s in superseded)
    v_max, a_max = limits(h)
    t, q, qd = h.arrays(origin_ns=h.setpoints[0][0])
    assert_no_jump(t, q, qd, v_max, a_max)


def missed_ticks(h):
    """The node's missed_ticks from its next `state` status."""
    seen = len(h.client.statuses)
    assert h.spin_until(lambda: any(s["event"] == "state" for s in h.client.statuses[seen:]), 5)
    return int([s for s in h.client.statuses[seen:] if s["event"] == "state"][-1]["missed_ticks"])


def hostile_joint_goals(h, rng):
    """Joint goals built from every field's edge values; each is invalid."""
    goals = []
    for value in EDGES:
        goals.append(h.goal([J1], [[value]], [2.0]))                     # positions
        goals.append(h.goal([J1, J2], [[0.0, value]]))                   # timed from the limits
        for field in ("velocities", "accelerations"):
            rows = [[0.0, 0.0]]
            rows[0][1] = value
            goals.append(h.goal([J1, J2], [[0.0, -0.8]], [2.0], **{field: rows}))
    for sec, nanosec in ((2**31 - 1, 0), (2**31 - 1, 999_999_999), (-2**31, 0), (-1, 0),
                         (0, 2**32 - 1), (1, 1_000_000_000)):  # time_from_start's extremes
        extreme = h.goal([J1], [[0.1]], [1.0])
        extreme.points[0].time_from_start.sec = sec
        extreme.points[0].time_from_start.nanosec = nanosec
        goals.append(extreme)
    goals.append(h.goal([J1], [[0.1]], [1e9]))                 # 31 years
    goals.append(h.goal([J1], [[0.1], [0.2]], [2.0, 1.0]))
    goals.append(h.goal([J1], [[0.1]], [-1.0]))
    goals.append(h.goal([J1, J1], [[0.1, 0.1]]))
    goals.append(h.goal(["x" * 10_000], [[0.1]]))
    goals.append(h.goal(["panda_joint1 "], [[0.1]]))  # a NUL would end the string in DDS
    goals.append(h.goal(["ä€𝄞"], [[0.1]]))
    goals.append(h.goal([J1], [[0.1, 0.2]]))
    goals.append(h.goal([J1], [[0.1]] * 10_001, np.arange(1, 10_002) * 1e-3))  # > max_points
    goals.append(h.goal([J1, J2], [[0.0, -0.8]], [2.0], velocities=[[0.8, 0.0]]))  # not at rest
    bad_nanosec = h.goal([J1], [[0.1]], [1.0])
    bad_nanosec.points[0].time_from_start.nanosec = 1_500_000_000
    goals.append(bad_nanosec)
    for _ in range(20):  # random wrong lengths of velocities (2: the right one, at 1e30)
        n = int(rng.integers(1, 5))
        goals.append(h.goal([J1, J2], [[0.0, -0.8]], [2.0], velocities=[[0.1] * n]
                            if n != 2 else [[0.0, 1e30]]))
    return goals


def hostile_cartesian_goals(h):
    from geometry_msgs.msg import PoseStamped
    p0, quat0 = tip_pose(PANDA, PANDA.home)
    goals = []
    for value in EDGES + [10.0, 1e3]:
        for axis in range(3):
            offset = np.zeros(3)
            offset[axis] = value
            goals.append(line_goal(p0, quat0, offset - p0 if abs(value) > 1 else offset,
                                   time=4.0))
        goals.append(line_goal(p0, quat0, np.zeros(3), quaternion=[value, 0.0, 0.0, 1.0]))
        pose = PoseStamped()
        pose.pose.position.x = value
        pose.pose.orientation.w = 1.0
        goals.append(pose)
    for quaternion in ([0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 2.0]):
        goals.append(line_goal(p0, quat0, np.array([0.05, 0.0, 0.0]), quaternion=quaternion))
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.z = 0.4, 0.4
        (pose.pose.orientation.x, pose.pose.orientation.y, pose.pose.orientation.z,
         pose.pose.orientation.w) = quaternion
        goals.append(pose)
    many = line_goal(p0, quat0, np.array([0.05, 0.0, 0.0]), time=1.0)
    many.points = many.points * 10_001  # more than max_points
    goals.append(many)
    far = line_goal(p0, quat0, np.array([1e6, 0.0, 0.0]) - p0, time=4.0)
    goals.append(far)
    two_frames = line_goal(p0, quat0, np.array([0.05, 0.0, 0.0]))
    two_frames.joint_names = ["panda_hand_tcp", "panda_link7"]
    goals.append(two_frames)
    unknown = line_goal(p0, quat0, np.array([0.05, 0.0, 0.0]))
    unknown.joint_names = ["no_such_frame"]
    goals.append(unknown)
    return goals


def test_hostile_goals_are_rejected_while_a_goal_runs(ros, harness, server):
    """At least 300 hostile goals, each rejected with a documented reason; the running goal's
    setpoints still equal its plan, the stream keeps its rate, the node's memory is bounded."""
    h = harness
    settle(h)
    start_q, _ = h.last_state()
    rss_before = rss_bytes(server.pid)
    missed_before = missed_ticks(h)
    plans = len(h.plans)
    running = h.client.publish(h.goal([J3], [[0.4], [-0.4]], [8.0, 16.0]))
    assert h.accepted(running)["event"] == "accepted"
    assert h.spin_until(lambda: len(h.plans) > plans, 10)  # published after `accepted`
    plan_msg = h.plans[-1]
    rng = np.random.default_rng(11)
    goals = hostile_joint_goals(h, rng) + hostile_cartesian_goals(h)
    goals = goals * max(1, -(-300 // len(goals)))
    assert len(goals) >= 300
    sent = {}
    for goal in goals:
        tag = h.client.publish(goal)
        sent[tag] = time.monotonic()
        h.spin(0.01)
    answers = {}

    def all_answered():
        for s in h.client.statuses:
            if s.get("client_tag") in sent and s["event"] in FINAL_EVENTS:
                answers.setdefault(s["client_tag"], (s, time.monotonic()))
        return len(answers) == len(sent)

    assert h.spin_until(all_answered, 60), f"{len(sent) - len(answers)} goals got no answer"
    for tag, (status, _) in answers.items():
        assert status["event"] == "rejected", (status, goals[list(sent).index(tag)])
        assert status["reason"] in REASONS and status["reason"] != "internal", status
        assert status["detail"], status
    assert h.client.final_status(running, 30)["event"] == "succeeded"
    assert rss_bytes(server.pid) < rss_before + 300 * 2**20
    # The running goal's setpoints are its plan, and the stream kept its rate.
    h.spin(0.1)
    v_max, a_max = limits(h)
    expected = plan(np.array([start_q[[2]], [0.4], [-0.4]]), [0, 8, 16], method="quintic",
                    max_velocity=v_max[[2]], max_acceleration=a_max[[2]])
    origin = stamp_ns(plan_msg.header.stamp)
    t, q, qd = h.arrays(origin_ns=origin, since=0.0)
    t, q = t[t <= 16.0], q[t <= 16.0]
    np.testing.assert_allclose(q[:, 2], expected.sample(t)[0][:, 0], atol=1e-9)
    # Every tick is sent or counted as missed (the machine's stalls): none lost to the goals.
    ticks = round((t[-1] - t[0]) * 100) + 1
    assert ticks - len(t) <= missed_ticks(h) - missed_before, (ticks, len(t))
    assert_no_jump(*h.arrays(origin_ns=origin, since=0.0), v_max, a_max)


def test_the_executor_answers_while_a_long_goal_is_planned(harness):
    """A Cartesian goal of many poses takes a while to plan; cancel and the 1 Hz state answer
    meanwhile (the worker plans it), and the cancel cancels the goal being planned."""
    h = harness
    settle(h)
    q0, _ = h.last_state()
    p0, quat0 = tip_pose(PANDA, q0)
    goal = line_goal(p0, quat0, np.array([0.0, 0.0, 0.0]))
    step = np.array([0.0, 0.0, -0.1]) / 5000
    points = []
    for i in range(1, 5001):
        point = type(goal.points[0])()
        point.transforms = [type(goal.points[0].transforms[0])()]
        t = point.transforms[0]
        t.translation.x, t.translation.y = float(p0[0]), float(p0[1])
        t.translation.z = float(p0[2] + step[2] * i)
        t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w = (float(x) for x in quat0)
        point.time_from_start = duration_message(i * 0.005)
        points.append(point)
    goal.points = points
    tag = h.client.publish(goal)
    states_before = sum(s["event"] == "state" for s in h.client.statuses)
    h.get_parameters("interpolator")
    # The parameter service answered before the goal's plan was ready: the executor did not
    # wait for the planner (with planning in the executor, the goal's status came first).
    assert not h.client.events(tag), h.client.events(tag)
    reply = h.cancel()
    assert reply.success, reply.message
    assert h.client.final_status(tag, 60)["event"] == "canceled", h.client.events(tag)
    h.spin(1.5)
    assert sum(s["event"] == "state" for s in h.client.statuses) > states_before


def test_goals_wait_for_the_measured_state(ros):
    """With robot feedback on and no measured state yet, the node sends no setpoint and
    refuses goals with no_state (and stays up)."""
    from conftest import start_server, stop_server
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from trajectory_server.client import GoalClient
    server = start_server("nostate", joint_states_topic="/nobody_publishes_this")
    node = ros.create_node(f"nostate_client_{id(server)}")
    try:
        client = GoalClient(node, "/nostate")
        assert client.wait_for_server(30)
        goal = JointTrajectory(joint_names=[J1], points=[JointTrajectoryPoint(
            positions=[0.1], time_from_start=duration_message(1.0))])
        _, final = client.send(goal, 15)
        assert final is not None and final["event"] == "rejected", final
        assert final["reason"] == "no_state" and "/nobody_publishes_this" in final["detail"]
        assert server.poll() is None
    finally:
        node.destroy_node()
        output = stop_server(server)
    assert "Traceback" not in output, output
