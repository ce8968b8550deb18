"""Cartesian goals through the node over DDS: straight lines solved by IK at every setpoint,
rejections that leave the stream running, and preemption between joint and Cartesian goals."""

import subprocess
import sys

import numpy as np
import pinocchio
import pytest
from test_node import assert_no_jump, limits, settle

from trajectory_server.cartesian import tip_pose
from trajectory_server.robot import load_robot

PANDA = load_robot("panda")


def line_goal(start_xyz, start_xyzw, offset, turn_deg=0.0, time=None, quaternion=None):
    from builtin_interfaces.msg import Duration
    from geometry_msgs.msg import Quaternion, Transform, Vector3
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
    rotation = pinocchio.Quaternion(np.array(start_xyzw)).toRotationMatrix()
    target = rotation @ pinocchio.exp3(np.array([0.0, 0.0, np.radians(turn_deg)]))
    q = quaternion if quaternion is not None else pinocchio.Quaternion(target).coeffs()
    x, y, z = np.array(start_xyz) + offset
    ns = round((time or 0.0) * 1e9)
    goal = MultiDOFJointTrajectory()
    goal.points = [MultiDOFJointTrajectoryPoint(
        transforms=[Transform(translation=Vector3(x=float(x), y=float(y), z=float(z)),
                              rotation=Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                  w=float(q[3])))],
        time_from_start=Duration(sec=ns // 10**9, nanosec=ns % 10**9))]
    return goal


@pytest.mark.parametrize("turn_deg", [0.0, 30.0])
def test_a_line_of_setpoints_stays_on_the_commanded_line(harness, turn_deg):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    p0, quat0 = tip_pose(PANDA, q0)
    offset = np.array([0.2, 0.0, 0.0])
    tag = h.client.publish(line_goal(p0, quat0, offset, turn_deg))
    final = h.client.final_status(tag, 30)
    assert final["event"] == "succeeded", h.client.events(tag)
    h.spin(0.1)
    t, q, qd = h.arrays(origin_ns=h.plan_start_ns(), since=0)
    r0 = pinocchio.Quaternion(np.array(quat0)).toRotationMatrix()
    w = np.array([0.0, 0.0, np.radians(turn_deg)])
    worst_distance = worst_angle = 0.0
    for positions in q:
        p, quat = tip_pose(PANDA, positions)
        s = float(np.clip((p - p0) @ offset / (offset @ offset), 0, 1))
        worst_distance = max(worst_distance, np.linalg.norm(p - (p0 + s * offset)))
        commanded = r0 @ pinocchio.exp3(s * w)
        actual = pinocchio.Quaternion(np.array(quat)).toRotationMatrix()
        worst_angle = max(worst_angle, np.linalg.norm(pinocchio.log3(commanded.T @ actual)))
    assert worst_distance < 1e-4 and worst_angle < 1e-3, (worst_distance, worst_angle)
    np.testing.assert_allclose(tip_pose(PANDA, q[-1])[0], p0 + offset, atol=1e-4)
    v_max, a_max = limits(h)
    assert_no_jump(t, q, qd, v_max, a_max)


def test_bad_cartesian_goals_are_rejected_and_the_stream_goes_on(harness):
    h = harness
    settle(h)
    q0, _ = h.last_state()
    p0, quat0 = tip_pose(PANDA, q0)
    count = len(h.setpoints)
    cases = [
        (line_goal(p0, quat0, np.array([2.0, 0.0, 0.0])), ("unreachable", "singularity")),
        (line_goal(p0, quat0, np.array([0.05, 0, 0]), quaternion=[0.0, 0.0, 0.0, 0.9]),
         ("quaternion_not_unit",)),
    ]
    unknown = line_goal(p0, quat0, np.array([0.05, 0, 0]))
    unknown.joint_names = ["no_such_frame"]
    cases.append((unknown, ("unknown_frame",)))
    for goal, reasons in cases:
        tag, final = h.send(goal, timeout=30)
        assert final["event"] == "rejected" and final["reason"] in reasons, final
    h.spin(0.3)
    assert len(h.setpoints) > count + 20
    np.testing.assert_allclose(h.last_state()[0], q0)  # holding where it was


def test_cartesian_and_joint_goals_preempt_each_other_without_a_jump(harness):
    h = harness
    settle(h)
    v_max, a_max = limits(h)
    q0, _ = h.last_state()
    first = h.client.publish(h.goal(["panda_joint1"], [[q0[0] + 1.0]]))
    h.spin(0.35)  # moving fast
    p, quat = tip_pose(PANDA, h.last_state()[0])
    line = h.client.publish(line_goal(p, quat, np.array([0.0, 0.0, -0.1])))
    assert h.client.final_status(first, 10)["event"] == "preempted"
    assert h.accepted(line)["event"] == "accepted"
    h.spin(0.6)  # along the line
    back = h.client.publish(h.goal(["panda_joint1", "panda_joint2"], [q0[:2]]))
    assert h.client.final_status(line, 10)["event"] == "preempted"
    assert h.client.final_status(back, 20)["event"] == "succeeded"
    h.spin(0.1)
    t, q, qd = h.arrays(origin_ns=h.setpoints[0][0])
    assert_no_jump(t, q, qd, v_max, a_max)


def test_send_pose(harness):
    h = harness
    settle(h)
    p, quat = tip_pose(PANDA, h.last_state()[0])
    pose = ",".join(f"{v:.9f}" for v in [p[0], p[1] + 0.05, p[2], *quat])
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "send", "--pose", pose,
                             "--frame", "panda_link0", "--time", "1.0"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "succeeded" in result.stdout


def test_pose_goal_reaches_the_pose_timed_from_the_limits(harness):
    from geometry_msgs.msg import PoseStamped
    h = harness
    settle(h)
    p, quat = tip_pose(PANDA, h.last_state()[0])
    publisher = h.node.create_publisher(PoseStamped, "/trajectory_server/pose_goal", 10)
    assert h.spin_until(lambda: publisher.get_subscription_count() > 0, 10)
    goal = PoseStamped()
    goal.header.frame_id = "panda_link0#pose-test"
    goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = p[0], p[1], p[2] - 0.08
    (goal.pose.orientation.x, goal.pose.orientation.y, goal.pose.orientation.z,
     goal.pose.orientation.w) = (float(v) for v in quat)
    publisher.publish(goal)
    final = h.client.final_status("panda_link0#pose-test", 30)
    assert final is not None and final["event"] == "succeeded", h.client.statuses[-3:]
    h.spin(0.1)
    np.testing.assert_allclose(tip_pose(PANDA, h.last_state()[0])[0], p - [0, 0, 0.08],
                               atol=1e-4)
