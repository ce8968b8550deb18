"""`trajectory_server sim-robot`: a small simulated controller for the demo and the tests.

It follows a node's ~/joint_setpoints as a position-controlled joint with a first-order lag
does, q' = (q_set - q) / lag (seconds), integrated exactly between setpoints:
q <- q_set + (q - q_set) exp(-dt / lag); its velocity is that of the lag, (q_set - q) / lag.
It publishes sensor_msgs/JointState on `joint_states` (relative: remap it, default /joint_states)
at `--rate` Hz, from `--initial` (rad) until the first setpoint arrives. `--stall-after S` stops
following S seconds after the first setpoint (a robot that stops short), to trip tolerances.
"""

import argparse
import math
import time

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(prog="trajectory_server sim-robot", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--server", default="/trajectory_server",
                        help="the node whose setpoints it follows (default /trajectory_server)")
    parser.add_argument("--topic", default="/joint_states", help="where it publishes")
    parser.add_argument("--joints", required=True, help="comma-separated joint names")
    parser.add_argument("--initial", required=True, help="comma-separated start positions, rad")
    parser.add_argument("--lag", type=float, default=0.02, help="time constant, s (0.02)")
    parser.add_argument("--rate", type=float, default=100.0, help="publish rate, Hz (100)")
    parser.add_argument("--stall-after", type=float, default=math.inf,
                        help="stop following this many seconds after the first setpoint")
    args, ros_args = parser.parse_known_args(argv)
    joints = args.joints.split(",")
    q = np.array([float(v) for v in args.initial.split(",")])
    if len(q) != len(joints) or not np.isfinite(q).all() or not args.lag > 0 or \
            not args.rate > 0:
        parser.error("--initial needs one finite value per joint; --lag and --rate > 0")

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    rclpy.init(args=["sim_robot", *ros_args])
    node = rclpy.create_node("sim_robot")
    robot = LaggingJoints(q, args.lag)
    first = [None]

    def on_setpoint(msg):
        now = time.monotonic()
        first[0] = first[0] or now
        if now - first[0] <= args.stall_after:
            order = [list(msg.name).index(n) for n in joints]
            robot.target = np.array(msg.position)[order]

    publisher = node.create_publisher(JointState, args.topic, 10)

    def publish():
        robot.advance(time.monotonic())
        stamp = node.get_clock().now().to_msg()
        msg = JointState(name=joints, position=robot.q.tolist(), velocity=robot.qd.tolist())
        msg.header.stamp = stamp
        publisher.publish(msg)

    node.create_subscription(JointState, f"{args.server.rstrip('/')}/joint_setpoints",
                             on_setpoint, QoSProfile(depth=10,
                                                     reliability=ReliabilityPolicy.RELIABLE))
    node.create_timer(1.0 / args.rate, publish)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class LaggingJoints:
    """Joints that follow `target` with a first-order lag of `lag` seconds (exact steps)."""

    def __init__(self, q, lag):
        self.q = np.array(q, dtype=float)
        self.qd = np.zeros_like(self.q)
        self.target = self.q.copy()
        self.lag = lag
        self._time = None

    def advance(self, now):
        """Move to time `now` (s, monotonic) toward the current target."""
        if self._time is not None:
            decay = math.exp(-(now - self._time) / self.lag)
            self.q = self.target + (self.q - self.target) * decay
        self.qd = (self.target - self.q) / self.lag
        self._time = now
