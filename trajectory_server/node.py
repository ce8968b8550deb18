"""The trajectory_server ROS 2 node: goals in, a fixed-rate JointState setpoint stream out.

Topics, services and the action (relative to the node, so namespaces and remaps work):
  ~/joint_trajectory        trajectory_msgs/JointTrajectory          joint goals (subscribed)
  ~/cartesian_trajectory    trajectory_msgs/MultiDOFJointTrajectory  Cartesian goals (subscribed)
  ~/pose_goal               geometry_msgs/PoseStamped                one pose (subscribed)
  ~/joint_setpoints         sensor_msgs/JointState                   one setpoint per tick, always
  ~/status                  diagnostic_msgs/DiagnosticStatus         every goal event; state at 1 Hz
  ~/planned_trajectory      trajectory_msgs/JointTrajectory          the accepted plan (latched)
  ~/cancel                  std_srvs/Trigger                         brake to rest and hold
  ~/follow_joint_trajectory control_msgs/FollowJointTrajectory       (action.py, where available)
  ~/controller_state        control_msgs/JointTrajectoryControllerState
  ~/query_state             control_msgs/QueryTrajectoryState
  joint_states_topic        sensor_msgs/JointState                   robot feedback (optional)
Units: radians, seconds; every stamp is on the node's ROS clock (the system clock as of start-up,
advanced by the monotonic clock: see stream.stream_clock).
"""

import collections
import dataclasses
import functools
import gc
import itertools
import math
import re
import sys
import threading
import traceback
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from geometry_msgs.msg import PoseStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory

from .interpolation import METHODS
from .messages import duration_message, duration_seconds, stamp_ns, time_message
from .cartesian import CartesianSettings, check_cartesian_goal, plan_cartesian_motion
from .client import FINAL_EVENTS
from .errors import GoalRejected
from .limits import Limits
from .motion import (JointGoal, Motion, Settings, brake_motion, check_joint_goal,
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
FEEDBACK_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Robot feedback: best effort matches every publisher; only the newest state matters."""
QUEUE_DEPTH = 5000
"""Depth of the goal subscriptions and of ~/status: a burst of 1,000 goals (and their 2,000
statuses) is taken whole, none lost."""
WORKER_STOP_TIMEOUT = 0.5  # s: at shutdown, how long a plan under way may take to finish
GOAL_TOPICS = ((JointTrajectory, "~/joint_trajectory"),
               (MultiDOFJointTrajectory, "~/cartesian_trajectory"),
               (PoseStamped, "~/pose_goal"))

@dataclass
class GoalInfo:
    goal_id: int
    client_tag: str
    interpolator: str
    end: float = math.inf  # seconds from the stream epoch
    final: bool = False    # its final event (succeeded, preempted, ...) is decided; under the lock
    action: object = None  # the action goal it carries out (action.ActionGoal), told of its end
    settles: bool = False  # at its end the action decides (goal tolerance), not the stream


@dataclass(frozen=True)
class CartesianGoal:
    """A Cartesian goal as the planner takes it: poses (xyz m, quaternion xyzw) in base_frame,
    times in seconds (None: from the limits), the tip frame (empty: tip_frame)."""
    frame: str
    base_frame: str
    poses: list
    times: list


@dataclass(frozen=True)
class GoalRequest:
    """A goal as the planning worker takes it: the message, and the parameters in force when it
    arrived (they apply to the next goal)."""
    info: GoalInfo
    stamp_ns: int          # header.stamp in ns; 0: start now
    message: object        # JointTrajectory, MultiDOFJointTrajectory or PoseStamped
    settings: Settings
    limits: Limits
    cartesian: CartesianSettings
    tip_frame: str         # of Cartesian goals that name none
    allow_partial: bool    # joint goals may name some of the joints


@dataclass
class Pending:
    """A motion to switch to at `start` (seconds), with the goal it carries out (None: a brake)."""
    start: float
    motion: Motion
    goal: GoalInfo


class TrajectoryServer(Node):
    """See the module docstring. Three threads share the motion under a lock: the executor takes
    messages, service and parameter calls and publishes every status; a planning worker plans
    the goals in order; the stream (a TickLoop) sends one setpoint per tick and only marks the
    goal events it brings, for the executor to publish."""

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
        self._period = 1.0 / self.rate_hz
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        deep = QoSProfile(depth=QUEUE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._setpoints = self.create_publisher(JointState, "~/joint_setpoints", reliable)
        self._status = self.create_publisher(DiagnosticStatus, "~/status", deep)
        self._planned = self.create_publisher(JointTrajectory, "~/planned_trajectory", latched)
        goal_topics = []
        for msg_type, name in GOAL_TOPICS:
            topic = self.resolve_topic_name(name)
            goal_topics.append(self.create_subscription(
                msg_type, name, functools.partial(self._on_goal, topic=topic), deep))
        self._robot_index = np.array(index)
        self._recording_state = "off"
        self._events = []  # (kind, payload) marked by any thread, published by the executor
        self._events_ready = self.create_guard_condition(self._publish_events)
        self._recorder = None
        self._recorded = set()  # the topics the recorder has a channel for
        self.create_service(Trigger, "~/cancel", self._on_cancel)

        self.feedback_topic = self.get_parameter("joint_states_topic").value
        self.measured = None  # (q, qd) (J,) each, from feedback_topic; qd NaN where not sent
        self._motion = None if self.feedback_topic else Motion(np.array(initial, dtype=float))
        self.no_state = f"no measured joint state on {self.feedback_topic} yet"
        self._settling = []  # action goals past their plan's end, awaiting their goal tolerance
        self._pending = []  # Pending motions in start order; each continues the one before
        self._active = None
        self._last_tick = -1
        self._goal_ids = itertools.count(1)
        self._plan_margin = MIN_PLAN_MARGIN  # seconds from now to the first tick a plan may use
        self._work = collections.deque()  # GoalRequests for the worker; None: stop
        self._work_ready = threading.Condition(self._lock)
        self._planning_goal = None  # the GoalInfo the worker plans now
        self._warm_up(initial)
        self._controller = self._controller_interfaces()
        endpoints = [(self._setpoints, reliable), (self._status, deep), (self._planned, latched)]
        endpoints += [(subscription, deep) for subscription in goal_topics]
        if self._controller is not None:
            endpoints.append((self._controller.state_publisher, reliable))
        if self.feedback_topic:
            endpoints.append((self._start_feedback(), FEEDBACK_QOS))
        self._recorder = self._start_recording(endpoints)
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
        self._worker = threading.Thread(target=self._plan_goals, name="trajectory_server-planner",
                                        daemon=True)
        self._worker.start()
        text = (f"streaming {j} joints of {self.robot.name} at {self.rate_hz:g} Hz on "
                f"{self.resolve_topic_name('~/joint_setpoints')} (setpoint thread: "
                f"{self._loop.scheduling}); goals on "
                f"{self.resolve_topic_name('~/joint_trajectory')}")
        if priority and not self._loop.scheduling.startswith("SCHED_FIFO"):
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _warm_up(self, initial):
        """Plan once with every interpolator, so that the first goal does not pay for first use
        (imports, caches) in its latency."""
        _, limits = self._planning()
        motion = Motion(np.array(initial, dtype=float))
        brake_motion(motion, 0.0, limits, jerk_limited=True)
        for method in METHODS:
            goal = JointGoal(self.joint_names[:1], [[float(initial[0]) + 1e-3]], [0.0])
            plan_joint_goal(goal, self.joint_names, motion, 0.0, limits,
                            Settings(interpolator=method), self._period)

    def _controller_interfaces(self):
        """The FollowJointTrajectory action, ~/controller_state and ~/query_state, where
        control_msgs can be imported (a ROS install, or the set-up's build)."""
        from . import control
        if control.MISSING:
            self.get_logger().warning(f"no ~/follow_joint_trajectory, ~/controller_state or "
                                      f"~/query_state: {control.MISSING}")
            return None
        from .action import ControllerInterfaces
        return ControllerInterfaces(self, control)

    def _start_feedback(self):
        """Robot feedback: the measured state from joint_states_topic. The stream starts from
        the first complete one; until then goals are refused (no_state). Returns the
        subscription."""
        self._feedback_index = {name: k for k, name in enumerate(self.joint_names)}
        self._feedback_name = self.resolve_topic_name(self.feedback_topic)
        self._measuring = np.full((2, len(self.joint_names)), np.nan)
        timeout = self.get_parameter("joint_states_timeout").value
        self._feedback_timer = self.create_timer(timeout, self._feedback_late)
        return self.create_subscription(JointState, self.feedback_topic, self._on_joint_states,
                                        FEEDBACK_QOS)

    def _feedback_late(self):
        self._feedback_timer.cancel()
        if self.measured is None:
            self.get_logger().warning(f"{self.no_state} after "
                                      f"{self.get_parameter('joint_states_timeout').value:g} s: "
                                      f"goals are refused (no_state) until it arrives")

    def _on_joint_states(self, msg, message_info):
        """A measured state: every joint's position (and velocity where sent) is kept; the
        first complete one starts the stream; then the tracking error and the action's
        tolerances are checked."""
        self._record(msg, message_info, self._feedback_name)
        for i, name in enumerate(msg.name):
            k = self._feedback_index.get(name)
            if k is None:
                continue
            if i < len(msg.position) and math.isfinite(msg.position[i]):
                self._measuring[0, k] = msg.position[i]
            if i < len(msg.velocity) and math.isfinite(msg.velocity[i]):
                self._measuring[1, k] = msg.velocity[i]
        if np.isnan(self._measuring[0]).any():
            return
        self.measured = (self._measuring[0].copy(), self._measuring[1].copy())
        with self._lock:
            starting = self._motion is None
            if starting:
                self._motion = Motion(self.measured[0].copy())
        if starting:
            self.get_logger().info(f"streaming from the measured state on {self.feedback_topic}")
        self._check_tracking()
        if self._controller is not None:
            self._controller.on_measured()

    def _check_tracking(self):
        """Abort the running goal and brake when the measured position is farther from the
        setpoint than max_tracking_error (0: off)."""
        limit = np.broadcast_to(np.array(self.get_parameter("max_tracking_error").value,
                                         dtype=float), (len(self.joint_names),))
        with self._lock:
            active = self._active
        if active is None or not limit.any():
            return
        desired = self.state_at(self._now_ns())
        error = np.abs(self.measured[0] - desired[0])
        over = (limit > 0) & (error > limit)
        if over.any():
            k = int(np.argmax(over))
            detail = (f"joint {self.joint_names[k]} is {error[k]:.6g} rad from its setpoint, "
                      f"more than max_tracking_error {limit[k]:g} rad: braking")
            self.stop_goal(active, "aborted", ERROR, detail, reason="tracking_error",
                           detail=detail)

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
                        * value("acceleration_scaling"),
                        np.array(value("max_jerk"), dtype=float))
        return settings, limits

    # --- time ----------------------------------------------------------------------------------

    def _seconds(self, ns):
        """ROS clock nanoseconds -> seconds since the stream epoch."""
        return (ns - self._epoch_ns) / 1e9

    def _cartesian_settings(self, settings):
        """The Cartesian planning parameters in force (interpolator auto: quintic, since a pose
        carries no velocities)."""
        value = self.get_parameter
        return CartesianSettings(
            interpolator="quintic" if settings.interpolator == "auto" else settings.interpolator,
            pass_through=settings.pass_through, on_limit=settings.on_limit,
            max_points=settings.max_points, max_duration=settings.max_duration,
            **{name: float(value(name).value) for name in CARTESIAN_NUMBERS})

    # --- the state, for the controller interfaces -------------------------------------------

    def now_ns(self):
        """The node's ROS clock, integer ns (the stream's clock)."""
        return self._now_ns()

    def seconds(self, ns):
        """ROS clock nanoseconds -> seconds since the stream epoch."""
        return self._seconds(ns)

    def state_at(self, t_ns):
        """(q, qd, qdd), each (J,), that the stream sends at t_ns; None before a measured state
        has arrived (robot feedback)."""
        t = self._seconds(t_ns)
        with self._lock:
            motion = self._motion_at(t)
        return None if motion is None else motion.sample(t)

    def actual_state(self, desired):
        """The measured (q, qd, qdd) where known (robot feedback), the setpoint `desired`
        elsewhere: accelerations are never measured, velocities only when the robot sends
        them."""
        measured = self.measured
        if measured is None:
            return desired
        q, qd = measured
        return q, np.where(np.isnan(qd), desired[1], qd), desired[2]

    def is_running(self, info):
        with self._lock:
            return info is self._active

    def is_settling(self, info):
        with self._lock:
            return info in self._settling

    def publish(self, publisher, msg):
        """Publish (and record) from the executor."""
        self._publish(publisher, msg)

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
        """The setpoint for tick k. The goal events it brings (switch, preemption, end) are only
        marked here, for the executor to publish: the stream thread never waits on a status."""
        t = self._seconds(deadline_ns)
        marked = False
        with self._lock:
            if self._motion is None:  # no measured state yet: nothing to command
                self._last_tick = k
                return
            while self._pending and t >= self._pending[0].start:
                switch = self._pending.pop(0)
                if self._active is not None:
                    marked |= self._mark_final(
                        self._active, "preempted", WARN,
                        f"replaced by goal {switch.goal.goal_id}" if switch.goal
                        else "replaced by a brake")
                self._motion, self._active = switch.motion, switch.goal
            q, qd, _ = self._motion.sample(t)
            self._last_tick = k
            if self._active is not None and t >= self._active.end:
                if self._active.settles:
                    self._settling.append(self._active)
                    marked = True
                else:
                    marked |= self._mark_final(self._active, "succeeded", OK, "goal reached")
                self._active = None
        msg = JointState(name=self.joint_names, position=q.tolist(), velocity=qd.tolist())
        msg.header.stamp = time_message(deadline_ns)
        self._publish(self._setpoints, msg)
        if marked:
            self._events_ready.trigger()

    def _install(self, request, goal, earliest_ns):
        """Plan `goal` (None: a brake to rest) from the first tick at or after earliest_ns that
        the stream has not reached yet, continuing what the stream will be running then, and
        switch to the result on that tick; the goals of the pending motions it drops (those that
        would have started later) are preempted. Returns the Pending installed, or None if the
        goal was canceled while it was planned.

        If nothing is left to run from that tick on (the arm is at rest), the plan does not
        depend on when it starts: it is made for that tick, then moved to the first tick the
        stream has not reached once it is ready. Otherwise it starts from the state a planning
        margin ahead (1.5 times the last planning time), and is made again if the stream got
        there first, or if another plan (a cancel's brake) was installed meanwhile."""
        info = request.info if request else None
        for _ in range(8):
            with self._lock:
                now = self._now_ns()
                k, start, base = self._free_tick(max(earliest_ns, now))
                at_rest = base.end <= start
                if not at_rest:
                    k, start, base = self._free_tick(
                        max(earliest_ns, now + round(self._plan_margin * 1e9)))
            began = self._now_ns()
            motion = self._build(request, goal, start, base)
            spent = (self._now_ns() - began) / 1e9
            with self._lock:
                if info is not None and info.final:
                    return None
                if at_rest:
                    moved_k, moved_start, moved_base = self._free_tick(
                        max(earliest_ns, self._now_ns()))
                    if moved_base is base:
                        k, start, motion = moved_k, moved_start, motion.moved(start, moved_start)
                if self._last_tick < k and self._free_tick(self._loop.deadline_ns(k))[2] is base:
                    pending = Pending(start, motion, info)
                    self._install_locked(pending)
                    self._plan_margin = min(max(MIN_PLAN_MARGIN, 0.5 * self._plan_margin,
                                                1.5 * spent), MAX_PLAN_MARGIN)
                    return pending
            self._plan_margin = min(max(self._plan_margin, 2 * spent), MAX_PLAN_MARGIN)
        raise GoalRejected("busy", "the stream moved on before the plan was ready, 8 times")

    def _install_locked(self, pending):
        """Put `pending` in the queue of motions, dropping those after it; mark the events.
        Under the lock."""
        info = pending.goal
        for dropped in self._pending:
            if dropped.start > pending.start and dropped.goal is not None:
                self._mark_final(dropped.goal, "preempted", WARN,
                                 f"replaced by goal {info.goal_id} before it started" if info
                                 else "replaced by a brake before it started")
        self._pending = [p for p in self._pending if p.start <= pending.start] + [pending]
        for settling in self._settling:
            self._mark_final(settling, "preempted", WARN,
                             f"replaced by goal {info.goal_id}" if info else "replaced by a brake")
        self._settling.clear()
        if info is None:
            return
        info.end = pending.motion.end
        trajectory = pending.motion.parts[-1].trajectory
        duration = info.end - pending.start
        self._mark(info, "accepted", OK, f"{info.interpolator} over {duration:.3f} s"
                   + (f" (time stretched x{trajectory.time_scale:.4g} to fit the limits)"
                      if trajectory.time_scale > 1 else ""),
                   duration=f"{duration:.9g}", time_scale=f"{trajectory.time_scale:.9g}",
                   start=f"{pending.start + self._epoch_ns / 1e9:.9f}")

    def _free_tick(self, t_ns):
        """(k, start, base): the first tick at or after t_ns that the stream has not reached,
        its time in seconds, and the motion the stream will be running then. Under the lock."""
        k = max(self._last_tick + 1, self._loop.index_at_or_after(t_ns))
        start = self._seconds(self._loop.deadline_ns(k))
        return k, start, self._motion_at(start)

    def _motion_at(self, t):
        """The motion the stream runs at t (seconds): the last pending one that has started by
        then, else the current one (None before a measured state). Under the lock."""
        earlier = [p for p in self._pending if p.start <= t]
        return earlier[-1].motion if earlier else self._motion

    def _build(self, request, goal, start, base):
        """The Motion that carries out `goal` (a JointGoal, a CartesianGoal, or None: brake to
        rest) from `start` (seconds), continuing `base`. Raises GoalRejected."""
        if goal is None:
            settings, limits = (request.settings, request.limits) if request else \
                self._planning()
            return brake_motion(base, start, limits, settings.interpolator == "jerk_limited")
        if isinstance(goal, JointGoal):
            return plan_joint_goal(goal, self.joint_names, base, start, request.limits,
                                   request.settings, self._period)
        return plan_cartesian_motion(
            self.robot, self._robot_index, base, start, goal.poses, goal.times,
            goal.frame or request.tip_frame, goal.base_frame, request.limits,
            request.cartesian, self._period)

    # --- goals ---------------------------------------------------------------------------------

    def _record(self, msg, message_info, topic):
        """Record a received message with its receive and source times."""
        if topic in self._recorded:
            self._recorder.write(topic, msg, message_info["received_timestamp"],
                                 message_info["source_timestamp"])

    def _on_goal(self, msg, message_info, topic):
        """A goal message on one of the three topics: recorded, then submitted."""
        self._record(msg, message_info, topic)
        self.submit(msg)

    def submit(self, msg, action=None, tag=None):
        """Number a goal (JointTrajectory, MultiDOFJointTrajectory or PoseStamped) and queue it
        for the planning worker with the parameters in force now; returns its GoalInfo. Cheap,
        so that a storm of goals is taken as fast as it comes; the worker answers every one.
        `action`: the action goal it carries out; `tag`: its client_tag (default
        header.frame_id)."""
        settings, limits = self._planning()
        info = GoalInfo(next(self._goal_ids), msg.header.frame_id if tag is None else tag,
                        settings.interpolator, action=action,
                        settles=action is not None and bool(self.feedback_topic))
        request = GoalRequest(info, stamp_ns(msg.header.stamp), msg, settings, limits,
                              self._cartesian_settings(settings),
                              self.get_parameter("tip_frame").value,
                              self.get_parameter("allow_partial_joints_goal").value)
        with self._work_ready:
            if self._motion is None:
                self._mark_final(info, "rejected", ERROR, self.no_state, reason="no_state",
                                 detail=self.no_state)
                self._events_ready.trigger()
                return info
            self._work.append(request)
            self._work_ready.notify()
        return info

    def _plan_goals(self):
        """The planning worker: plan and install the queued goals in order, and answer each.
        A goal with a newer goal behind it that starts now is not planned: it would be replaced
        at once (preempted, "superseded before planning")."""
        while True:
            with self._work_ready:
                while not self._work:
                    self._work_ready.wait()
                request = self._work.popleft()
                if request is None:
                    return
                newer = next((r for r in self._work if r is not None and r.stamp_ns == 0), None)
                self._planning_goal = request.info
            if newer is not None:
                self._supersede(request, newer)
            elif not request.info.final:  # not canceled while it waited
                self._plan(request)
            self._planning_goal = None
            self._events_ready.trigger()

    def _supersede(self, request, newer):
        """A goal that a newer one replaces before it is planned: checked as far as it can be
        without planning (rejected if that fails), else preempted."""
        try:
            goal = None
            if not (isinstance(request.message, JointTrajectory) and not request.message.points):
                goal = self._goal(request)
                request = self._resolved(request, goal)
            if isinstance(goal, JointGoal):
                check_joint_goal(goal, self.joint_names, request.limits, request.settings)
            elif goal is not None:
                check_cartesian_goal(self.robot, self._robot_index, goal.poses, goal.times,
                                     goal.frame or request.tip_frame, goal.base_frame,
                                     request.cartesian)
        except GoalRejected as rejection:
            self._reject(request.info, rejection)
            return
        with self._lock:
            self._mark_final(request.info, "preempted", WARN,
                             f"superseded before planning by goal {newer.info.goal_id}")

    def _plan(self, request):
        """Plan one goal and install it, or mark it rejected. An empty JointTrajectory stops:
        the goals that run or wait are canceled, and it brakes to rest (as JTC does)."""
        info = request.info
        try:
            if isinstance(request.message, JointTrajectory) and not request.message.points:
                self._cancel_all(f"stopped by goal {info.goal_id} (an empty trajectory)",
                                 keep=info)
                goal = None
            else:
                goal = self._goal(request)
                request = self._resolved(request, goal)
                self._reject_past(request.stamp_ns, goal.times)
            pending = self._install(request, goal, request.stamp_ns)
        except GoalRejected as rejection:
            self._reject(info, rejection)
            return
        except Exception as error:  # a fault of ours: answer, say so, keep the node running
            self._reject(info, GoalRejected("internal", f"{type(error).__name__}: {error}"))
            return
        if pending is not None:
            plan = self._plan_message(pending)
            with self._lock:
                self._events.append(("plan", plan))

    def _reject(self, info, rejection):
        """Mark a goal rejected with the rejection's reason and detail."""
        with self._lock:
            self._mark_final(info, "rejected", ERROR, rejection.detail, reason=rejection.reason,
                             detail=rejection.detail)

    def _resolved(self, request, goal):
        """`request` with interpolator `auto` resolved for `goal` (JTC's rule: linear for
        positions only, cubic with velocities, quintic with accelerations; Cartesian goals:
        quintic), and joint goals' point fields fitted to the method: cubic ignores given
        accelerations, the spline given accelerations and interior velocities (it sets them
        for continuous acceleration), so that MoveIt's p, v, a at every point plan with
        either."""
        method = request.settings.interpolator
        if method == "auto":
            if not isinstance(goal, JointGoal):
                method = "quintic"
            elif any(goal.accelerations):
                method = "quintic"
            else:
                method = "cubic" if any(goal.velocities) else "linear"
            request.info.interpolator = method
        if isinstance(goal, JointGoal) and method in ("cubic", "spline"):
            goal.accelerations[:] = [[] for _ in goal.accelerations]
            if method == "spline" and any(goal.velocities):
                last = goal.velocities[-1]
                goal.velocities[:] = [[0.0] * len(v) for v in goal.velocities[:-1]] + [last]
        return dataclasses.replace(request, settings=dataclasses.replace(
            request.settings, interpolator=method))

    def _goal(self, request):
        """The message as the planner takes it (seconds, radians): a JointGoal or a
        CartesianGoal. Raises GoalRejected for what the message itself gets wrong."""
        msg = request.message
        if isinstance(msg, PoseStamped):
            p, o = msg.pose.position, msg.pose.orientation
            return CartesianGoal("", _base_frame(msg.header), [((p.x, p.y, p.z),
                                                                (o.x, o.y, o.z, o.w))], None)
        times = [duration_seconds(p.time_from_start, f"points[{i}].time_from_start")
                 for i, p in enumerate(msg.points)]
        if isinstance(msg, JointTrajectory):
            if not request.allow_partial and sorted(msg.joint_names) != sorted(self.joint_names):
                missing = sorted(set(self.joint_names) - set(msg.joint_names))
                raise GoalRejected("partial_joints", f"joint_names: {', '.join(missing)} missing "
                                                     f"(allow_partial_joints_goal is false)")
            return JointGoal(list(msg.joint_names), [p.positions for p in msg.points], times,
                             [list(p.velocities) for p in msg.points],
                             [list(p.accelerations) for p in msg.points])
        if len(msg.joint_names) > 1:
            raise GoalRejected("invalid_input", f"joint_names: one frame per goal, got "
                                                f"{list(msg.joint_names)}")
        for i, point in enumerate(msg.points):
            if len(point.transforms) != 1:
                raise GoalRejected("invalid_input", f"points[{i}].transforms: one transform per "
                                                    f"point (one frame per goal), got "
                                                    f"{len(point.transforms)}")
            if point.velocities or point.accelerations:
                raise GoalRejected("invalid_input", f"points[{i}]: velocities and accelerations "
                                                    f"(twists) are not supported yet; give poses "
                                                    f"and times only")
        if not msg.points:
            raise GoalRejected("no_points", "points is empty")
        poses = [((t.translation.x, t.translation.y, t.translation.z),
                  (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w))
                 for point in msg.points for t in point.transforms]
        return CartesianGoal(msg.joint_names[0] if msg.joint_names else "",
                             _base_frame(msg.header), poses, times if any(times) else None)

    def _reject_past(self, stamp_ns, times):
        now = self._now_ns()
        if stamp_ns and times and stamp_ns + round(max(times) * 1e9) < now:
            raise GoalRejected("ends_in_past", f"header.stamp + time_from_start ends "
                                               f"{(now - stamp_ns) / 1e9 - max(times):.3f} s in "
                                               f"the past")

    def _on_cancel(self, request, response):
        """~/cancel: cancel every goal, and brake to rest."""
        goals = self._cancel_all("canceled: braking to rest")
        if not goals:
            response.success, response.message = False, "no goal is running"
            return response
        self._install(None, None, 0)
        response.success = True
        response.message = f"canceled goal {', '.join(str(g.goal_id) for g in goals)}"
        return response

    def _cancel_all(self, message, keep=None):
        """Mark canceled every goal that runs, waits to start, is planned or waits to be planned
        (but `keep`); returns them. The caller brakes."""
        with self._lock:
            queued = [r.info for r in self._work if r is not None]
            goals = [g for g in [self._active, self._planning_goal]
                     + [p.goal for p in self._pending] + queued + self._settling
                     if g is not None and g is not keep and not g.final]
            for goal in goals:
                self._mark_final(goal, "canceled", WARN, message)
        self._events_ready.trigger()
        return goals

    def stop_goal(self, info, event, level, message, **values):
        """End one goal with `event` (canceled, aborted): if it runs or waits to start, the
        joints brake to rest; if it waits to be planned, it is dropped. False if it had ended."""
        with self._lock:
            moving = info is self._active or any(p.goal is info for p in self._pending)
            if info in self._settling:
                self._settling.remove(info)
            ended = self._mark_final(info, event, level, message, **values)
        self._events_ready.trigger()
        if ended and moving:
            self._install(None, None, 0)
        return ended

    # --- reporting -----------------------------------------------------------------------------

    def _mark(self, goal, event, level, message, **values):
        """Queue a goal event for the executor to publish (goal None: an event of the node's).
        Under the lock; the caller triggers _events_ready."""
        self._events.append(("status", (event, goal, level, message, values)))

    def _mark_final(self, goal, event, level, message, **values):
        """Mark the one final event of a goal; False if it had one already. Under the lock."""
        if goal.final:
            return False
        goal.final = True
        self._mark(goal, event, level, message, **values)
        return True

    def _publish_events(self):
        """The executor's side: publish the statuses and plans the other threads marked."""
        with self._lock:
            events, self._events = self._events, []
        for kind, payload in events:
            if kind == "plan":
                self._publish(self._planned, payload)
            else:
                self._report(*payload)

    def _publish_status(self, level, message, values):
        """One ~/status message with these key-value pairs."""
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(),
                                  message=message, hardware_id=self.robot.name)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        self._publish(self._status, status)

    def _report(self, event, goal, level, message, values):
        """A goal event (goal None: an event of the node's) on ~/status and in the log."""
        keys = {"event": event, "goal_id": str(goal.goal_id) if goal else "",
                "client_tag": goal.client_tag if goal else "",
                "interpolator": goal.interpolator if goal else ""}
        keys.update(values)
        self._publish_status(level, message, keys)
        if goal is not None and goal.action is not None and event in FINAL_EVENTS:
            goal.action.finish(event, message, values)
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
            recording = self._recording_state
        if self._recorder is not None:
            recording = self._recorder.describe()
        values = {"event": "state", "goal_id": str(active.goal_id) if active else "",
                  "client_tag": active.client_tag if active else "",
                  "state": "executing" if active else "idle",
                  "missed_ticks": str(self._loop.missed), "sent_ticks": str(self._loop.sent),
                  "scheduling": self._loop.scheduling, "recording": recording}
        self._publish_status(OK, values["state"], values)

    def _plan_message(self, pending):
        """The plan's knots (positions, velocities, accelerations, times) from its start state."""
        knot_times = {0.0}
        for part in pending.motion.parts:
            offset = part.start - pending.start
            knot_times.update(offset + np.unique(part.trajectory.knot_times))
        msg = JointTrajectory(joint_names=self.joint_names)
        msg.header.stamp = time_message(self._epoch_ns + round(pending.start * 1e9))
        for t in sorted(knot_times):
            q, qd, qdd = pending.motion.sample(pending.start + t)
            msg.points.append(JointTrajectoryPoint(
                positions=q.tolist(), velocities=qd.tolist(), accelerations=qdd.tolist(),
                time_from_start=duration_message(t)))
        return msg

    def shutdown(self):
        """Stop the stream, the planning worker and the recording; bounded whatever their state."""
        self._loop.stop()
        with self._work_ready:
            self._work.appendleft(None)
            self._work_ready.notify()
        self._worker.join(timeout=WORKER_STOP_TIMEOUT)
        if self._recorder is not None:
            self._recorder.close()
            # ROS has shut down by now (Ctrl-C, SIGTERM): no rosout, so straight to stderr.
            lost = self._recorder.lost or self._recorder.error is not None
            print(f"[{'ERROR' if lost else 'INFO'}] [{self.get_name()}]: recorded to "
                  f"{self._recorder.describe()}", file=sys.stderr, flush=True)

    # --- recording -----------------------------------------------------------------------------

    def _start_recording(self, endpoints):
        """A Recorder of every topic the node publishes and subscribes, when `record` is set. A
        record_path no file can be made at (it exists, a read-only folder, ...) does not stop
        the stream: the node runs without recording and says so (recording_failed)."""
        if not self.get_parameter("record").value:
            return None
        from .recording import Recorder, RecordingError, record_path_problem
        path = self.get_parameter("record_path").value
        problem = record_path_problem(path)
        if problem:
            self._recording_failed(problem)
            return None
        parameters = {name: self.get_parameter(name).value for name in TABLE}
        recorder = Recorder(path, parameters, on_error=self._recording_failed)
        for endpoint, qos in endpoints:
            try:
                recorder.add_topic(endpoint.topic_name, endpoint.msg_type, qos)
            except RecordingError as error:  # no .msg definition to record it with
                self.get_logger().warning(f"not recording {endpoint.topic_name}: {error}")
                continue
            self._recorded.add(endpoint.topic_name)
        self.get_logger().info(f"recording to {recorder.path}")
        return recorder

    def _recording_failed(self, error):
        """From the recorder's thread: recording has stopped; the stream goes on. Said once as
        an event, and in every `state` status from then on."""
        with self._lock:
            self._recording_state = f"failed: {error}"
            self._mark(None, "recording_failed", ERROR, f"recording stopped: {error}",
                       detail=str(error))
        self._events_ready.trigger()

    def _publish(self, publisher, msg):
        """Publish, and record what was published: serialized once, for both."""
        if publisher.topic_name not in self._recorded:
            publisher.publish(msg)
            return
        data = serialize_message(msg)
        publisher.publish(data)
        now = self._now_ns()
        self._recorder.write(publisher.topic_name, data, now, now)


def _base_frame(header):
    """The frame a Cartesian goal's poses are in: header.frame_id up to a '#' (what follows is
    a client tag, so that `send --pose` can follow its goal)."""
    return header.frame_id.split("#", 1)[0]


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
        _spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _spin(node):
    """rclpy.spin, but a callback that raises (a bug of ours) is logged with its traceback and
    the node goes on: the stream must not lose its executor over one message."""
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while node.context.ok():
        try:
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception:
            node.get_logger().error(f"a callback failed (a bug: please report it):\n"
                                    f"{traceback.format_exc()}")


def _one_line(error):
    """An error's message on one line, without rcl's source locations (", at file.c:352")."""
    return " ".join(re.sub(r", at \S+:\d+", "", str(error)).split())
