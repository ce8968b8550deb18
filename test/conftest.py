"""Shared fixtures: a ROS domain of this test run's own, the node in a separate process, and a
test-side rclpy node that sends goals and records what the server publishes."""

import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from trajectory_server.messages import stamp_ns

# One ROS_DOMAIN_ID per test run, so that parallel runs don't mix; localhost-only discovery.
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 200)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


def _ros():
    import rclpy
    return rclpy


@pytest.fixture(scope="session")
def ros():
    rclpy = _ros()
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def start_server(name="trajectory_server", *, new_session=False, arguments=(), **parameters):
    """The node in its own process, with ROS `arguments` (such as --params-file FILE), then
    -p name:=value parameters; `new_session`: in a process group of its own (with its recording
    process), so that a test can kill both."""
    args = [sys.executable, "-m", "trajectory_server", "--ros-args", "-r", f"__node:={name}",
            *arguments]
    for key, value in parameters.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        args += ["-p", f"{key}:={text}"]
    # The output goes to a file, not a pipe: a pipe nobody reads fills up (64 KiB) and then
    # blocks the node in its logger.
    log = tempfile.TemporaryFile("w+")
    process = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, text=True,
                               start_new_session=new_session)
    process.log = log
    return process


def server_output(process):
    """What the node printed so far (a process not made by start_server: all it printed)."""
    if not hasattr(process, "log"):
        return process.stdout.read() if process.stdout else ""
    process.log.flush()
    process.log.seek(0)
    return process.log.read()


def stop_server(process):
    """SIGINT, as Ctrl-C would; the node's output, for failure messages."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return server_output(process)


class Harness:
    """The test's side: goals out; setpoints, statuses and plans in."""

    def __init__(self, rclpy, server="/trajectory_server"):
        from rcl_interfaces.srv import GetParameters, SetParameters
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import JointTrajectory

        from trajectory_server.client import GoalClient
        self.rclpy = rclpy
        self.node = rclpy.create_node(f"test_harness_{os.getpid()}_{id(self)}")
        self.server = server
        self.client = GoalClient(self.node, server)
        self.setpoints = []   # (stamp seconds, positions, velocities, receive time)
        self.plans = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, f"{server}/joint_setpoints", self._setpoint,
                                      qos)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(JointTrajectory, f"{server}/planned_trajectory",
                                      self.plans.append, latched)
        self._cancel = self.node.create_client(Trigger, f"{server}/cancel")
        self._set = self.node.create_client(SetParameters, f"{server}/set_parameters")
        self._get = self.node.create_client(GetParameters, f"{server}/get_parameters")
        self.joint_names = None

    def _setpoint(self, msg):
        self.joint_names = list(msg.name)
        self.setpoints.append((stamp_ns(msg.header.stamp), np.array(msg.position),
                               np.array(msg.velocity), time.time()))

    def spin(self, seconds):
        self.client.spin_until(lambda: False, seconds)

    def spin_until(self, condition, timeout):
        return self.client.spin_until(condition, timeout)

    def wait_ready(self, timeout=30.0):
        assert self.client.wait_for_server(timeout), "the server did not come up"
        assert self.spin_until(lambda: len(self.setpoints) > 5, timeout), "no setpoints"

    def call(self, client, request, timeout=10.0):
        assert client.wait_for_service(timeout_sec=timeout)
        future = client.call_async(request)
        self.spin_until(future.done, timeout)
        assert future.done()
        return future.result()

    def cancel(self):
        from std_srvs.srv import Trigger
        return self.call(self._cancel, Trigger.Request())

    def set_parameters(self, **values):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
        return self.call(self._set, request).results

    def get_parameters(self, *names):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        reply = self.call(self._get, GetParameters.Request(names=list(names)))
        return [parameter_value_to_python(v) for v in reply.values]

    def goal(self, joints, positions, times=None, stamp=None, tag=None, velocities=None,
             accelerations=None):
        """A JointTrajectory; times None: all zero (timing from the limits)."""
        from trajectory_server.messages import duration_message, time_message
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        msg = JointTrajectory(joint_names=list(joints))
        msg.header.frame_id = tag or ""
        if stamp is not None:
            msg.header.stamp = time_message(round(stamp * 1e9))
        for i, p in enumerate(positions):
            point = JointTrajectoryPoint(positions=[float(x) for x in p], time_from_start=(
                duration_message(times[i] if times is not None else 0.0)))
            if velocities is not None:
                point.velocities = [float(x) for x in velocities[i]]
            if accelerations is not None:
                point.accelerations = [float(x) for x in accelerations[i]]
            msg.points.append(point)
        return msg

    def send(self, msg, timeout=30.0):
        """Publish and wait for the final status: (tag, final status dict)."""
        return self.client.send(msg, timeout)

    def accepted(self, tag, timeout=10.0):
        self.spin_until(lambda: any(s["event"] in ("accepted", "rejected")
                                    for s in self.client.events(tag)), timeout)
        return next(s for s in self.client.events(tag) if s["event"] in ("accepted", "rejected"))

    def arrays(self, origin_ns=0, since=-np.inf):
        """Setpoints stamped `since` seconds after origin_ns or later: times (K,) in seconds
        after origin_ns (exact: integer nanoseconds are subtracted first), positions (K, J),
        velocities (K, J)."""
        rows = [r for r in self.setpoints if (r[0] - origin_ns) * 1e-9 >= since]
        return (np.array([(r[0] - origin_ns) * 1e-9 for r in rows]),
                np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))

    def plan_start_ns(self):
        """The latest plan's t = 0 (its header.stamp) in nanoseconds."""
        return stamp_ns(self.plans[-1].header.stamp)

    def last_state(self):
        return self.setpoints[-1][1], self.setpoints[-1][2]

    def destroy(self):
        self.node.destroy_node()


@pytest.fixture(scope="module")
def server():
    """The node at its defaults (panda, 100 Hz, quintic), shared by a test module."""
    process = start_server()
    yield process
    stop_server(process)


@pytest.fixture
def harness(ros, server):
    assert server.poll() is None, f"the node has died:\n{server_output(server)[-5000:]}"
    h = Harness(ros)
    h.wait_ready()
    yield h
    h.destroy()
