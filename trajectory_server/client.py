"""A client of a running trajectory_server: send a goal and wait for its final status. Used by
`trajectory_server send` and the demo, for users without the ROS CLI."""

import time
import uuid

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from .messages import key_values

FINAL_EVENTS = ("succeeded", "rejected", "preempted", "canceled", "aborted")
QUEUE_DEPTH = 5000  # as the node's goal and status queues: a burst of goals loses no status


def status_values(status):
    """DiagnosticStatus -> dict of its values, with `message` and `level` added."""
    values = key_values(status)
    values.update(message=status.message, level=int.from_bytes(status.level, "little")
                  if isinstance(status.level, bytes) else int(status.level))
    return values


class GoalClient:
    """Publishes goals to `server`'s ~/joint_trajectory and follows its ~/status."""

    def __init__(self, node, server="/trajectory_server"):
        self.node = node
        self.server = server.rstrip("/")
        qos = QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        self._goals = node.create_publisher(JointTrajectory, f"{self.server}/joint_trajectory",
                                            qos)
        self._lines = node.create_publisher(MultiDOFJointTrajectory,
                                            f"{self.server}/cartesian_trajectory", qos)
        self._poses = node.create_publisher(PoseStamped, f"{self.server}/pose_goal", qos)
        self.statuses = []
        node.create_subscription(DiagnosticStatus, f"{self.server}/status",
                                 lambda msg: self.statuses.append(status_values(msg)), qos)

    def spin_until(self, condition, timeout):
        """Spin the node until condition() is true or timeout seconds pass; return condition()."""
        end = time.monotonic() + timeout
        while not condition() and time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.01)
        return condition()

    def wait_for_server(self, timeout=10.0):
        """True once the server subscribes to goals and publishes status."""
        return self.spin_until(lambda: self._goals.get_subscription_count() > 0 and
                               self.node.count_publishers(f"{self.server}/status") > 0, timeout)

    def publish(self, goal):
        """Publish a goal tagged with a unique client_tag; return the tag. Joint goals carry it
        as header.frame_id; Cartesian goals (MultiDOFJointTrajectory, PoseStamped), whose
        header.frame_id names the frame of their poses, as a '#' suffix to it."""
        unique = f"{self.node.get_name()}-{uuid.uuid4().hex[:12]}"
        if isinstance(goal, (MultiDOFJointTrajectory, PoseStamped)):
            if "#" not in goal.header.frame_id:
                goal.header.frame_id = f"{goal.header.frame_id}#{unique}"
            (self._lines if isinstance(goal, MultiDOFJointTrajectory) else
             self._poses).publish(goal)
        else:
            goal.header.frame_id = goal.header.frame_id or unique
            self._goals.publish(goal)
        return goal.header.frame_id

    def events(self, tag):
        return [s for s in self.statuses if s.get("client_tag") == tag]

    def final_status(self, tag, timeout):
        """The first final status (succeeded, rejected, preempted, ...) about `tag`, or None."""
        def final():
            return next((s for s in self.events(tag) if s["event"] in FINAL_EVENTS), None)
        self.spin_until(lambda: final() is not None, timeout)
        return final()

    def send(self, goal, timeout):
        """Publish and wait for the final status; returns (tag, status or None)."""
        tag = self.publish(goal)
        return tag, self.final_status(tag, timeout)
