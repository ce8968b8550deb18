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
import re
import sys
import threading
from dataclasses import dataclass

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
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
from .parameters import (CARTESIAN_NUMBERS, SIM_TIME_PROBLEM, TABLE, Context, ParameterError,
                         per_joint, refusal, robot_context, unknown)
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
        self._declare_parameters()
        self.joint_names = list(self._parameter_context.joint_names)
        j = len(self.joint_names)
        index = [self.robot.joint_names.index(n) for n in self.joint_names]
        self._lower, self._upper = self.robot.lower[index], self.robot.upper[index]
        self.rate_hz = float(self.get_parameter("rate_hz").value)
        initial = np.array(self.get_parameter("initial_positions").value, dtype=float)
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
             (goals, reliable), (lines, reliable), (poses, reliable)])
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

    def _declare_parameters(self):
        """Declare every parameter of parameters.TABLE, in its order, and check its start-up
        value: `robot` and `joint_names` come first, the other defaults and rules depend on
        them (self.robot, self._parameter_context). Raises ParameterError naming the first bad
        one."""
        if self.get_clock().ros_time_is_active:
            raise ParameterError("use_sim_time", SIM_TIME_PROBLEM)
        typos = unknown(self._parameter_overrides)  # rclpy would ignore them silently
        if typos:
            raise ParameterError(typos[0], "not a parameter of this node")
        self._parameter_context = Context()
        for spec in TABLE.values():
            descriptor = ParameterDescriptor(
                description=spec.description + (f" ({spec.unit})" if spec.unit else ""),
                additional_constraints=spec.rule.text, read_only=spec.read_only,
                dynamic_typing=True)  # types are the rules' to check, with the name
            value = self.declare_parameter(spec.name, spec.default_value(self._parameter_context),
                                           descriptor).value
            problem = spec.problem(value, self._parameter_context)
            if problem:
                raise ParameterError(spec.name, problem)
            if spec.name == "robot":
                try:
                    self.robot = load_robot(value)
                except ValueError as error:
                    raise ParameterError("robot", str(error)) from None
                self._parameter_context = robot_context(self.robot)
            elif spec.name == "joint_names":
                self._parameter_context = robot_context(self.robot, value)

    def _on_set_parameters(self, parameters):
        """Run-time changes: refused (all of them) with the reason when a rule of the table
        refuses one, for a deletion, an unknown or empty name, or sim time. Never raises: an
        exception here would end rclpy.spin, and the node."""
        try:
            for parameter in parameters:
                reason = refusal(parameter.name, parameter.value, self._parameter_context)
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        except Exception as error:  # a fault of a rule: refuse, say which
            return SetParametersResult(successful=False, reason=f"cannot check {parameters}: "
                                                                f"{error!r}")
        return SetParametersResult(successful=True)

    def _planning(self):
        """The settings and effective limits the next goal is planned with."""
        def value(name):
            return self.get_parameter(name).value

        blend = np.array(per_joint(value("blend_acceleration"), len(self.joint_names)))
        settings = Settings(interpolator=value("interpolator"),
                            blend_acceleration=blend if blend.any() else None,  # 0: max_acc.
                            pass_through=value("pass_through"), on_limit=value("on_limit"),
                            synchronize=value("synchronize"),
                            goal_position_tolerance=float(value("goal_position_tolerance")),
                            max_points=value("max_points"),
                            max_duration=float(value("max_duration")),
                            allow_nonzero_velocity_at_trajectory_end=value(
                                "allow_nonzero_velocity_at_trajectory_end"))
        limits = Limits(self._lower, self._upper,
                        np.array(value("max_velocity"), dtype=float) * value("velocity_scaling"),
                        np.array(value("max_acceleration"), dtype=float)
                        * value("acceleration_scaling"))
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

    def _start_recording(self, endpoints):
        """A Recorder of every topic the node publishes and subscribes, when `record` is set."""
        if not self.get_parameter("record").value:
            return None
        from .recording import Recorder, default_path
        path = self.get_parameter("record_path").value or default_path()
        parameters = {name: self.get_parameter(name).value for name in TABLE}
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
    node = None
    try:
        try:
            rclpy.init(args=args)
            node = TrajectoryServer()
        except (ValueError, ParameterException, rclpy_implementation.RCLError) as error:
            # A bad start-up parameter (rclpy's own type errors and `-p` rules rcl cannot
            # parse too) or robot: one line that names it, no traceback.
            print(f"trajectory_server: {_one_line(error)}", file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _one_line(error):
    """An error's message on one line, without rcl's source locations (", at file.c:352")."""
    return " ".join(re.sub(r", at \S+:\d+", "", str(error)).split())
