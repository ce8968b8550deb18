"""The trajectory_server ROS 2 node: joint goals in, a fixed-rate JointState setpoint stream out.

Topics and services (relative to the node, so namespaces and remaps work):
  ~/joint_trajectory     trajectory_msgs/JointTrajectory      goals (subscribed)
  ~/joint_setpoints      sensor_msgs/JointState               one setpoint per tick, always
  ~/status               diagnostic_msgs/DiagnosticStatus     every goal event, and state at 1 Hz
  ~/planned_trajectory   trajectory_msgs/JointTrajectory      the accepted plan (transient local)
  ~/cancel               std_srvs/Trigger                     brake to rest and hold
Units: radians, seconds; every stamp is on the node's ROS clock (the system clock as of start-up,
advanced by the monotonic clock: see stream.stream_clock).
"""

import gc
import itertools
import math
import sys
import threading
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from geometry_msgs.msg import PoseStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory

from .interpolation import METHODS
from .cartesian import CartesianSettings
from .errors import GoalRejected
from .limits import Limits
from .motion import (JointGoal, Motion, Settings, brake_motion, plan_cartesian_motion,
                     plan_joint_goal)
from .robot import load_robot
from .stream import TickLoop, stream_clock

NODE_NAME = "trajectory_server"
STATE_PERIOD = 1.0  # seconds between `event: state` statuses
GIL_SWITCH_INTERVAL = 1e-4  # seconds
MIN_PLAN_MARGIN, MAX_PLAN_MARGIN = 0.0005, 0.05
"""Seconds between a goal's arrival and the first tick its plan may start on while the arm moves:
1.5 times the last planning time, within these bounds (twice it after a plan that came too late
for its tick)."""
OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

# name: (default, description). None: empty, filled in from the robot at start-up.
PARAMETERS = {
    "robot": ("panda", "example-robot-data arm (panda, ur5, ur10, kinova, xarm7, z1) or a URDF "
                       "path; fixed at start-up"),
    "joint_names": (None, "joints to drive, in this order (default: the robot's arm joints); "
                          "fixed at start-up"),
    "rate_hz": (100.0, "setpoint rate in Hz; fixed at start-up"),
    "thread_priority": (50, "SCHED_FIFO priority (1-99) of the setpoint thread, if the system "
                            "allows it; 0: normal scheduling; fixed at start-up"),
    "interpolator": ("quintic", "linear | cubic | spline | quintic | lspb"),
    "blend_acceleration": (None, "lspb |acceleration| in rad/s^2: one value, or one per joint; "
                                 "empty: max_acceleration"),
    "pass_through": (False, "lspb: pseudo via points so every waypoint is reached exactly"),
    "max_velocity": (None, "per-joint velocity limits in rad/s (default: the URDF's)"),
    "max_acceleration": (None, "per-joint acceleration limits in rad/s^2 (default: the robot's "
                               "documented values)"),
    "velocity_scaling": (1.0, "factor in (0, 1] on max_velocity"),
    "acceleration_scaling": (1.0, "factor in (0, 1] on max_acceleration"),
    "on_limit": ("scale", "scale: stretch time to fit the limits; reject: refuse the goal"),
    "synchronize": (True, "all joints start and stop together"),
    "initial_positions": (None, "start-up positions in rad (default: the robot's home pose); "
                                "fixed at start-up"),
    "goal_position_tolerance": (1e-3, "rad: how far a first point at time 0 may be from the "
                                      "current setpoint"),
    "max_points": (10_000, "most points a goal may have"),
    "tip_frame": ("", "end-effector frame of Cartesian goals (default: the robot's, e.g. "
                      "panda_hand_tcp, tool0 for UR)"),
    "max_linear_velocity": (0.25, "m/s, Cartesian goals"),
    "max_linear_acceleration": (1.0, "m/s^2, Cartesian goals"),
    "max_angular_velocity": (1.0, "rad/s, Cartesian goals"),
    "max_angular_acceleration": (4.0, "rad/s^2, Cartesian goals"),
    "ik_position_tolerance": (1e-4, "m: IK must reach every sample this closely"),
    "ik_orientation_tolerance": (1e-3, "rad: IK must reach every sample this closely"),
    "singularity_threshold": (0.01, "smallest singular value of the 6xn tip Jacobian allowed "
                                    "along a Cartesian path"),
    "max_joint_step": (0.1, "rad per sample: a larger joint change between Cartesian samples "
                            "is a jump (rejected)"),
    "record": (False, "record every topic of the node to MCAP; fixed at start-up"),
    "record_path": ("", "MCAP file or folder (default runs/trajectory_server_<UTC time>.mcap); "
                        "fixed at start-up"),
}
FIXED = ("robot", "joint_names", "rate_hz", "thread_priority", "initial_positions", "record",
         "record_path")
CARTESIAN_NUMBERS = ("max_linear_velocity", "max_linear_acceleration", "max_angular_velocity",
                     "max_angular_acceleration", "ik_position_tolerance",
                     "ik_orientation_tolerance", "singularity_threshold", "max_joint_step")
NUMBERS = ("rate_hz", "velocity_scaling", "acceleration_scaling",
           "goal_position_tolerance") + CARTESIAN_NUMBERS
NUMBER_LISTS = ("blend_acceleration", "max_velocity", "max_acceleration", "initial_positions")


@dataclass
class GoalInfo:
    goal_id: int
    client_tag: str
    end: float          # seconds from the stream epoch
    interpolator: str
    final: bool = False  # its final status (succeeded, preempted, canceled) has been sent


@dataclass
class Pending:
    """A motion to switch to at `start` (seconds), with the goal it carries out (None: a brake)."""
    start: float
    motion: Motion
    goal: GoalInfo


class TrajectoryServer(Node):
    """See the module docstring. Goals are planned in the executor thread; the stream runs in a
    TickLoop thread; the two share the motion under a lock."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for name, (default, description) in PARAMETERS.items():
            if name == "joint_names":  # typed, but empty unless overridden
                default = Parameter.Type.STRING_ARRAY
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, read_only=name in FIXED,
                dynamic_typing=name in NUMBERS + NUMBER_LISTS + ("max_points", "thread_priority")))
        if self.get_clock().ros_time_is_active:
            raise ValueError("use_sim_time: the setpoint stream runs on the system clock")
        self.robot = load_robot(self.get_parameter("robot").value)
        self.joint_names = self._joint_names()
        j = len(self.joint_names)
        index = [self.robot.joint_names.index(n) for n in self.joint_names]
        self._lower, self._upper = self.robot.lower[index], self.robot.upper[index]
        self._validate_startup(index)
        self.rate_hz = float(self.get_parameter("rate_hz").value)
        initial = self._numbers("initial_positions")
        initial = self.robot.home[index] if initial is None else initial
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._lock = threading.Lock()
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._setpoints = self.create_publisher(JointState, "~/joint_setpoints", reliable)
        self._status = self.create_publisher(DiagnosticStatus, "~/status", reliable)
        self._planned = self.create_publisher(JointTrajectory, "~/planned_trajectory", latched)
        goals = self.create_subscription(JointTrajectory, "~/joint_trajectory",
                                         self._on_joint_goal, reliable)
        lines = self.create_subscription(MultiDOFJointTrajectory, "~/cartesian_trajectory",
                                         self._on_cartesian_goal, reliable)
        poses = self.create_subscription(PoseStamped, "~/pose_goal", self._on_pose_goal,
                                         reliable)
        self._goal_topic = goals.topic_name
        self._cartesian_topics = {MultiDOFJointTrajectory: lines.topic_name,
                                  PoseStamped: poses.topic_name}
        self._robot_index = np.array(index)
        self._recording_state = "off"
        self._recorder = self._start_recording(
            [(self._setpoints, reliable), (self._status, reliable), (self._planned, latched),
             (goals, reliable), (lines, reliable), (poses, reliable)], initial)
        self.create_service(Trigger, "~/cancel", self._on_cancel)

        self._motion = Motion(np.array(initial, dtype=float))
        self._pending = []  # Pending motions in start order; each continues the one before
        self._active = None
        self._last_tick = -1
        self._goal_ids = itertools.count(1)
        self._plan_margin = MIN_PLAN_MARGIN  # seconds from now to the first tick a plan may use
        self._warm_up()
        # What start-up made (modules, the robot model, rclpy's entities) lives as long as the
        # node: kept out of the garbage collector's sight, a full collection takes tens of
        # microseconds instead of ~20 ms holding the GIL, so it cannot stall the stream.
        gc.collect()
        gc.freeze()
        self._state_timer = self.create_timer(STATE_PERIOD, self._publish_state)
        priority = self.get_parameter("thread_priority").value
        self._now_ns = stream_clock()  # the ROS clock (system time; sim time is not supported)
        self._loop = TickLoop(self.rate_hz, self._now_ns, self._on_tick, priority=priority)
        self._epoch_ns = self._loop.epoch_ns
        self._loop.start()
        text = (f"streaming {j} joints of {self.robot.name} at {self.rate_hz:g} Hz on "
                f"{self.resolve_topic_name('~/joint_setpoints')} (setpoint thread: "
                f"{self._loop.scheduling}); goals on "
                f"{self.resolve_topic_name('~/joint_trajectory')}")
        if priority and not self._loop.scheduling.startswith("SCHED_FIFO"):
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _warm_up(self):
        """Plan once with every interpolator, so that the first goal does not pay for first use
        (imports, caches) in its latency."""
        _, limits = self._planning()
        for method in METHODS:
            goal = JointGoal(self.joint_names[:1], [[float(self._motion.hold_positions[0])
                                                     + 1e-3]], [0.0])
            plan_joint_goal(goal, self.joint_names, self._motion, 0.0, limits,
                            Settings(interpolator=method), 1.0 / self.rate_hz)

    # --- parameters ----------------------------------------------------------------------------

    def _value(self, name):
        """A parameter's value; None while it is declared but unset (empty lists)."""
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return None

    def _joint_names(self):
        names = self._value("joint_names")
        if not names:
            return list(self.robot.joint_names)
        unknown = [n for n in names if n not in self.robot.joint_names]
        if unknown or len(set(names)) != len(names):
            raise ValueError(f"joint_names: {unknown or 'duplicates'} not among the robot's "
                             f"joints {list(self.robot.joint_names)}")
        return list(names)

    def _numbers(self, name):
        """A numeric list parameter as a float array, or None when empty/unset."""
        value = self._value(name)
        return None if value is None or len(value) == 0 else np.array(value, dtype=float)

    def _validate_startup(self, index):
        """Check the start-up values, and store the effective per-joint limits as parameters so
        that clients read numbers, not empty placeholders."""
        defaults = {"max_velocity": self.robot.max_velocity[index],
                    "max_acceleration": self.robot.max_acceleration[index]}
        checked = {}
        for name in PARAMETERS:
            value = self._value(name)
            if name in defaults and (value is None or len(value) == 0):
                value = [float(v) for v in defaults[name]]
            problem = self._check(name, value, startup=True)
            if problem:
                raise ValueError(f"parameter {name}: {problem}")
            checked[name] = value
        initial = checked["initial_positions"]
        if initial is not None and len(initial):
            q = np.array(initial, dtype=float)
            bad = np.flatnonzero((q < self._lower) | (q > self._upper))
            if len(bad):
                k = int(bad[0])
                raise ValueError(f"parameter initial_positions: joint {self.joint_names[k]} at "
                                 f"{q[k]:g} rad is outside {self._lower[k]:g}..{self._upper[k]:g}")
        self.set_parameters([Parameter(n, value=[float(v) for v in checked[n]])
                             for n in defaults])

    def _check(self, name, value, startup=False):
        """Why `value` is not valid for parameter `name`, or None."""
        j = len(self.joint_names)
        if name in FIXED and not startup:
            return "fixed at start-up"
        if name in NUMBERS:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                return f"expected a number, got {value!r}"
            if name in ("velocity_scaling", "acceleration_scaling") and not 0 < value <= 1:
                return f"{value} is not in (0, 1]"
            if name == "rate_hz" and not 0 < value <= 10_000:
                return f"{value} Hz is not in (0, 10000]"
            if name in ("goal_position_tolerance", "singularity_threshold") and value < 0:
                return f"{value} is negative"
            if name in CARTESIAN_NUMBERS and name != "singularity_threshold" and value <= 0:
                return f"{value} must be positive"
        elif name in NUMBER_LISTS:
            if value is None or len(value) == 0:
                return "needs one value per joint" if name in ("max_velocity",
                                                                "max_acceleration") else None
            values = list(value)
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in values):
                return f"expected numbers, got {values!r}"
            allowed = (1, j) if name == "blend_acceleration" else (j,)
            if len(values) not in allowed:
                return f"{len(values)} values; expected {' or '.join(map(str, allowed))} " \
                       f"(joints {', '.join(self.joint_names)})"
            if name != "initial_positions" and not all(v > 0 for v in values):
                return f"values must be positive (inf for unlimited), got {values}"
            if not all(math.isfinite(v) for v in values) and name == "initial_positions":
                return f"values must be finite, got {values}"
        elif name == "interpolator" and value not in METHODS:
            return f"{value!r} is not one of {', '.join(METHODS)}"
        elif name == "tip_frame" and value and not self.robot.model.existFrame(value):
            return f"{value!r} is not a frame of {self.robot.name}"
        elif name == "on_limit" and value not in ("scale", "reject"):
            return f"{value!r} is neither 'scale' nor 'reject'"
        elif name == "max_points" and (isinstance(value, bool) or not isinstance(value, int)
                                       or value < 1):
            return f"expected a positive integer, got {value!r}"
        elif name == "thread_priority" and (isinstance(value, bool) or not isinstance(value, int)
                                            or not 0 <= value <= 99):
            return f"expected an integer in 0..99, got {value!r}"
        return None

    def _on_set_parameters(self, parameters):
        for parameter in parameters:
            problem = self._check(parameter.name, parameter.value)
            if problem:
                return SetParametersResult(successful=False,
                                           reason=f"{parameter.name}: {problem}")
        return SetParametersResult(successful=True)

    def _planning(self):
        """The settings and effective limits the next goal is planned with."""
        value = self.get_parameter
        blend = self._numbers("blend_acceleration")
        if blend is not None:
            blend = np.broadcast_to(blend, (len(self.joint_names),)).copy()
        settings = Settings(interpolator=value("interpolator").value, blend_acceleration=blend,
                            pass_through=value("pass_through").value,
                            on_limit=value("on_limit").value,
                            synchronize=value("synchronize").value,
                            goal_position_tolerance=float(value("goal_position_tolerance").value),
                            max_points=value("max_points").value)
        limits = Limits(self._lower, self._upper,
                        self._numbers("max_velocity") * value("velocity_scaling").value,
                        self._numbers("max_acceleration") * value("acceleration_scaling").value)
        return settings, limits

    # --- time ----------------------------------------------------------------------------------

    def _seconds(self, ns):
        """ROS clock nanoseconds -> seconds since the stream epoch."""
        return (ns - self._epoch_ns) / 1e9

    def _stamp(self, seconds):
        ns = self._epoch_ns + round(seconds * 1e9)
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    # --- the stream ----------------------------------------------------------------------------

    def _on_tick(self, k, deadline_ns):
        """One tick of the stream. Once ROS has shut down (on Ctrl-C rclpy's signal handler
        invalidates the context before main() stops the stream) the stream stops, rather than
        fail to publish."""
        try:
            self._tick(k, deadline_ns)
        except Exception:
            if self.context.ok():
                raise
            self._loop.stop()

    def _tick(self, k, deadline_ns):
        """The setpoint for tick k, and the goal events it brings (switch, preemption, end)."""
        t = self._seconds(deadline_ns)
        preempted, finished = [], None
        with self._lock:
            while self._pending and t >= self._pending[0].start:
                switch = self._pending.pop(0)
                if self._active is not None and not self._active.final:
                    preempted.append((self._active, switch.goal))
                self._motion, self._active = switch.motion, switch.goal
            q, qd, _ = self._motion.sample(t)
            self._last_tick = k
            if self._active is not None and t >= self._active.end:
                finished, self._active = self._active, None
        msg = JointState(name=self.joint_names, position=q.tolist(), velocity=qd.tolist())
        msg.header.stamp = Time(sec=deadline_ns // 1_000_000_000,
                                nanosec=deadline_ns % 1_000_000_000)
        self._publish(self._setpoints, msg)
        for old, new in preempted:
            self._final("preempted", old, WARN, f"replaced by goal {new.goal_id}" if new
                        else "replaced by a brake")
        if finished is not None:
            self._final("succeeded", finished, OK, "goal reached")

    def _install(self, build, earliest_ns, goal):
        """Plan with `build(start, motion)` from the first tick at or after earliest_ns that the
        stream has not reached yet, continuing what the stream will be running then, and switch
        to the result on that tick. Returns the Pending installed and the goals of the pending
        motions it drops (those that would have started later).

        If nothing is left to run from that tick on (the arm is at rest), the plan does not
        depend on when it starts: it is made for that tick, then moved to the first tick the
        stream has not reached once it is ready. Otherwise it starts from the state a planning
        margin ahead (1.5 times the last planning time), and is made again if the stream got
        there first."""
        for _ in range(8):
            with self._lock:
                now = self._now_ns()
                k, start, base = self._free_tick(max(earliest_ns, now))
                at_rest = base.end <= start
                if not at_rest:
                    k, start, base = self._free_tick(
                        max(earliest_ns, now + round(self._plan_margin * 1e9)))
            began = self._now_ns()
            motion = build(start, base)
            spent = (self._now_ns() - began) / 1e9
            with self._lock:
                if at_rest:
                    moved_k, moved_start, moved_base = self._free_tick(
                        max(earliest_ns, self._now_ns()))
                    if moved_base is base:
                        k, start, motion = moved_k, moved_start, motion.moved(start, moved_start)
                if self._last_tick < k:
                    dropped = [p.goal for p in self._pending if p.start > start and p.goal]
                    pending = Pending(start, motion, goal)
                    self._pending = [p for p in self._pending if p.start <= start] + [pending]
                    self._plan_margin = min(max(MIN_PLAN_MARGIN, 0.5 * self._plan_margin,
                                                1.5 * spent), MAX_PLAN_MARGIN)
                    return pending, dropped
            self._plan_margin = min(max(self._plan_margin, 2 * spent), MAX_PLAN_MARGIN)
        raise GoalRejected("busy", "the stream moved on before the plan was ready, 8 times")

    def _free_tick(self, t_ns):
        """(k, start, base): the first tick at or after t_ns that the stream has not reached,
        its time in seconds, and the motion the stream will be running then. Under the lock."""
        k = max(self._last_tick + 1, self._loop.index_at_or_after(t_ns))
        start = self._seconds(self._loop.deadline_ns(k))
        earlier = [p for p in self._pending if p.start <= start]
        return k, start, earlier[-1].motion if earlier else self._motion

    # --- goals ---------------------------------------------------------------------------------

    def _record(self, msg, message_info, topic=None):
        """Record a received goal with its receive and source times."""
        if self._recorder is not None:
            self._recorder.write(topic or self._cartesian_topics[type(msg)], msg,
                                 message_info["received_timestamp"],
                                 message_info["source_timestamp"])

    def _reject_past(self, stamp_ns, times):
        now = self._now_ns()
        if stamp_ns and times and stamp_ns + round(max(times) * 1e9) < now:
            raise GoalRejected("ends_in_past", f"header.stamp + time_from_start ends "
                                               f"{(now - stamp_ns) / 1e9 - max(times):.3f} s in "
                                               f"the past")

    def _on_joint_goal(self, msg, message_info):
        self._record(msg, message_info, self._goal_topic)

        def prepare():
            settings, limits = self._planning()
            goal = JointGoal(list(msg.joint_names), [list(p.positions) for p in msg.points],
                             [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                              for p in msg.points],
                             [list(p.velocities) for p in msg.points],
                             [list(p.accelerations) for p in msg.points])
            return goal.times, lambda start, motion: plan_joint_goal(
                goal, self.joint_names, motion, start, limits, settings, 1.0 / self.rate_hz)

        self._submit(msg.header, prepare)

    def _submit(self, header, prepare):
        """Number a goal, plan and install it, and report it: `prepare()` checks the message
        and returns (times, build) for `_install`, or raises GoalRejected."""
        info = GoalInfo(next(self._goal_ids), header.frame_id, math.inf,
                        self.get_parameter("interpolator").value)
        stamp_ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
        try:
            times, build = prepare()
            self._reject_past(stamp_ns, times)
            pending, dropped = self._install(build, stamp_ns, info)
        except GoalRejected as rejection:
            info.final = True
            self._report("rejected", info, ERROR, rejection.detail, reason=rejection.reason,
                         detail=rejection.detail)
            return
        self._accepted(info, pending, dropped)

    def _accepted(self, info, pending, dropped):
        """Statuses and the plan, once a goal is installed."""
        info.end = pending.motion.end
        for old in dropped:
            self._final("preempted", old, WARN, f"replaced by goal {info.goal_id} before it "
                                                f"started")
        trajectory = pending.motion.parts[-1].trajectory
        duration = info.end - pending.start
        self._report("accepted", info, OK, f"{info.interpolator} over {duration:.3f} s"
                     + (f" (time stretched x{trajectory.time_scale:.4g} to fit the limits)"
                        if trajectory.time_scale > 1 else ""),
                     duration=f"{duration:.9g}",
                     time_scale=f"{trajectory.time_scale:.9g}",
                     start=f"{pending.start + self._epoch_ns / 1e9:.9f}")
        self._publish_plan(pending)

    def _on_cartesian_goal(self, msg, message_info):
        """MultiDOFJointTrajectory: joint_names[0] the tip frame (empty: tip_frame), one
        transform per point (metres, quaternion xyzw), header.frame_id the frame they are in."""
        self._record(msg, message_info)
        rejection = None
        if len(msg.joint_names) > 1:
            rejection = ("invalid_input", f"joint_names: one frame per goal, got "
                                          f"{list(msg.joint_names)}")
        for i, point in enumerate(msg.points):
            if rejection is None and len(point.transforms) != 1:
                rejection = ("invalid_input", f"points[{i}].transforms: one transform per point "
                                              f"(one frame per goal), got {len(point.transforms)}")
            if rejection is None and (point.velocities or point.accelerations):
                rejection = ("invalid_input", f"points[{i}]: velocities and accelerations "
                                              f"(twists) are not supported yet; give poses and "
                                              f"times only")
        poses = [((t.translation.x, t.translation.y, t.translation.z),
                  (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w))
                 for point in msg.points for t in point.transforms[:1]]
        times = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points]
        frame = msg.joint_names[0] if msg.joint_names else ""
        self._cartesian(msg.header, frame, poses, times, rejection)

    def _on_pose_goal(self, msg, message_info):
        """PoseStamped: one pose, reached on a straight line, timed from the limits."""
        self._record(msg, message_info)
        p, o = msg.pose.position, msg.pose.orientation
        self._cartesian(msg.header, "", [((p.x, p.y, p.z), (o.x, o.y, o.z, o.w))], [0.0], None)

    def _cartesian(self, header, frame, poses, times, rejection):
        """A Cartesian goal: header.frame_id is the frame the poses are in; a '#' and what follows
        is a client tag, not part of the frame name (so `send --pose` can follow its goal)."""
        base_frame = header.frame_id.split("#", 1)[0]

        def prepare():
            if rejection is not None:
                raise GoalRejected(*rejection)
            if not poses:
                raise GoalRejected("no_points", "points is empty")
            settings, limits = self._planning()
            value = self.get_parameter
            cartesian = CartesianSettings(
                interpolator=settings.interpolator, pass_through=settings.pass_through,
                on_limit=settings.on_limit,
                **{name: float(value(name).value) for name in CARTESIAN_NUMBERS})
            tip = frame or value("tip_frame").value or ""
            return times, lambda start, motion: plan_cartesian_motion(
                self.robot, self._robot_index, motion, start, poses,
                times if any(times) else None, tip, base_frame, limits, cartesian,
                1.0 / self.rate_hz)

        self._submit(header, prepare)

    def _on_cancel(self, request, response):
        with self._lock:
            goals = [g for g in [self._active] + [p.goal for p in self._pending]
                     if g is not None and not g.final]
        if not goals:
            response.success, response.message = False, "no goal is running"
            return response
        for goal in goals:
            self._final("canceled", goal, WARN, "canceled: braking to rest")
        _, limits = self._planning()
        self._install(lambda start, motion: brake_motion(motion, start, limits), 0, None)
        response.success = True
        response.message = f"canceled goal {', '.join(str(g.goal_id) for g in goals)}"
        return response

    # --- reporting -----------------------------------------------------------------------------

    def _final(self, event, goal, level, message):
        """The one final status of a goal."""
        if not goal.final:
            goal.final = True
            self._report(event, goal, level, message)

    def _publish_status(self, level, message, values):
        """One ~/status message with these key-value pairs."""
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(),
                                  message=message, hardware_id=self.robot.name)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self._publish(self._status, status)

    def _report(self, event, goal, level, message, **values):
        """A goal event (goal None: an event of the node's) on ~/status and in the log."""
        keys = {"event": event, "goal_id": str(goal.goal_id) if goal else "",
                "client_tag": goal.client_tag if goal else "",
                "interpolator": goal.interpolator if goal else ""}
        keys.update(values)
        self._publish_status(level, message, keys)
        text = f"goal {keys['goal_id'] or '-'} {event}: {message}"
        if level == ERROR:  # one call site per severity: rclpy's logger insists
            self.get_logger().error(text)
        elif level == WARN:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _publish_state(self):
        with self._lock:
            active = self._active or next((p.goal for p in self._pending if p.goal), None)
        values = {"event": "state", "goal_id": str(active.goal_id) if active else "",
                  "client_tag": active.client_tag if active else "",
                  "state": "executing" if active else "idle",
                  "missed_ticks": str(self._loop.missed), "sent_ticks": str(self._loop.sent),
                  "scheduling": self._loop.scheduling, "recording": self._recording_state}
        self._publish_status(OK, values["state"], values)

    def _publish_plan(self, pending):
        """The plan's knots (positions, velocities, accelerations, times) from its start state."""
        knot_times = {0.0}
        for part in pending.motion.parts:
            offset = part.start - pending.start
            knot_times.update(offset + np.unique(part.trajectory.knot_times))
        msg = JointTrajectory(joint_names=self.joint_names)
        msg.header.stamp = self._stamp(pending.start)
        for t in sorted(knot_times):
            q, qd, qdd = pending.motion.sample(pending.start + t)
            ns = round(t * 1e9)
            msg.points.append(JointTrajectoryPoint(
                positions=q.tolist(), velocities=qd.tolist(), accelerations=qdd.tolist(),
                time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
        self._publish(self._planned, msg)

    def shutdown(self):
        self._loop.stop()
        if self._recorder is not None:
            self._recorder.close()
            self.get_logger().info(f"recorded to {self._recorder.path}")

    # --- recording -----------------------------------------------------------------------------

    def _start_recording(self, endpoints, initial):
        """A Recorder of every topic the node publishes and subscribes, when `record` is set."""
        if not self._value("record"):
            return None
        from .recording import Recorder, default_path
        path = self._value("record_path") or default_path()
        parameters = {name: self._value(name) for name in PARAMETERS}
        parameters.update(joint_names=list(self.joint_names),
                          initial_positions=[float(v) for v in initial])
        self._recording_state = str(path)
        recorder = Recorder(path, parameters, on_error=self._recording_failed)
        for endpoint, qos in endpoints:
            recorder.add_topic(endpoint.topic_name, endpoint.msg_type, qos)
        with self._lock:
            if recorder.error is None:
                self._recording_state = str(recorder.path)
        self.get_logger().info(f"recording to {recorder.path}")
        return recorder

    def _recording_failed(self, error):
        """From the recorder's thread: recording has stopped; the stream goes on. Said once as
        an event, and in every `state` status from then on."""
        with self._lock:
            self._recording_state = f"failed: {error}"
        self._report("recording_failed", None, ERROR, f"recording stopped: {error}",
                     detail=str(error))

    def _publish(self, publisher, msg):
        """Publish, and record what was published: serialized once, for both."""
        if self._recorder is None:
            publisher.publish(msg)
            return
        data = serialize_message(msg)
        publisher.publish(data)
        now = self._now_ns()
        self._recorder.write(publisher.topic_name, data, now, now)


def main(args=None):
    # The stream thread must get the GIL back within a fraction of a period when it wakes up,
    # not after CPython's default 5 ms switch interval while a goal is being planned.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    rclpy.init(args=args)
    node = None
    try:
        node = TrajectoryServer()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as error:  # a bad start-up parameter or robot: say which, no traceback
        print(f"trajectory_server: {error}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
