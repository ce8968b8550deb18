"""Benchmark: FollowJointTrajectory against the topic, goal sent -> accepted and goal sent -> the
first setpoint of its plan, the node at 1 kHz (or --rate), each goal from rest.

    .venv/bin/python bench/bench_action.py [--trials 20] [--rate 1000]

"accepted" is the action's goal response received (action) or the `accepted` status received
(topic), on this process's clock; "first setpoint" is the `start` the accepted status gives (the
stamp of the plan's first tick) minus the send time, so this subscriber's own backlog does not
count. It prints how many goals of each kind it measured: fewer than --trials is a failed run.
"""

import argparse
import os
import random
import subprocess
import sys
import time

import numpy as np

os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(100, 199)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from trajectory_server import control  # noqa: E402
from trajectory_server.messages import duration_message, key_values  # noqa: E402

SERVER = "/trajectory_server"


def spin_until(node, condition, timeout):
    end = time.monotonic() + timeout
    while not condition() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.005)
    return condition()


def goal(i):
    msg = JointTrajectory(joint_names=["panda_joint1"])
    msg.points = [JointTrajectoryPoint(positions=[0.3 * (-1) ** i],
                                       time_from_start=duration_message(0.5))]
    return msg


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--rate", type=float, default=1000.0)
    args = parser.parse_args()
    if control.MISSING:
        sys.exit(f"bench_action: {control.MISSING}")
    server = subprocess.Popen([sys.executable, "-m", "trajectory_server", "--ros-args", "-p",
                               f"rate_hz:={args.rate}"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node("bench_action")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    statuses = []
    node.create_subscription(DiagnosticStatus, f"{SERVER}/status",
                             lambda m: statuses.append((time.time_ns(), key_values(m))), qos)
    topic = node.create_publisher(JointTrajectory, f"{SERVER}/joint_trajectory", qos)
    action = ActionClient(node, control.FollowJointTrajectory, f"{SERVER}/follow_joint_trajectory")
    try:
        assert action.wait_for_server(timeout_sec=30), "no action server"
        assert spin_until(node, lambda: topic.get_subscription_count() > 0, 30)
        results = {"topic": [], "action": []}
        for i in range(2 * (args.trials + 1)):
            kind = ("topic", "action")[i % 2]
            msg = goal(i)
            sent = time.time_ns()
            if kind == "topic":
                msg.header.frame_id = tag = f"bench-{i}"
                topic.publish(msg)
                accepted_at = None
            else:
                future = action.send_goal_async(control.FollowJointTrajectory.Goal(trajectory=msg))
                spin_until(node, future.done, 5)
                accepted_at = time.time_ns()
                tag = f"action:{bytes(future.result().goal_id.uuid).hex()}"

            def status():
                return next(((t, s) for t, s in statuses if s.get("client_tag") == tag
                             and s.get("event") == "accepted"), None)

            if spin_until(node, lambda: status() is not None, 5):
                received, values = status()
                accepted_at = accepted_at or received
                if i >= 2:  # the first of each kind opens its DDS connections
                    results[kind].append(((accepted_at - sent) * 1e-6,
                                          (float(values["start"]) - sent * 1e-9) * 1e3))
            spin_until(node, lambda: False, 0.8)  # back to rest
        print(f"# bench_action: node at {args.rate:g} Hz, goals from rest, {os.cpu_count()} cores")
        print("| entry | goals measured | sent -> accepted p50 ms | max ms | "
              "sent -> first setpoint p50 ms | max ms |")
        print("|---|---|---|---|---|---|")
        for kind, rows in results.items():
            values = np.array(rows).reshape(-1, 2)
            print(f"| {kind} | {len(rows)} of {args.trials} | {np.median(values[:, 0]):.2f} | "
                  f"{values[:, 0].max():.2f} | {np.median(values[:, 1]):.2f} | "
                  f"{values[:, 1].max():.2f} |")
        if any(len(rows) < args.trials for rows in results.values()):
            sys.exit("bench_action: some goals were not measured (a failed run)")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        server.terminate()
        server.wait(timeout=10)


if __name__ == "__main__":
    main()
