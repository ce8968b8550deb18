"""~/follow_joint_trajectory (control_msgs/action/FollowJointTrajectory), ~/controller_state
(JointTrajectoryControllerState) and ~/query_state (QueryTrajectoryState), with the semantics of
ros2_controllers' joint_trajectory_controller (JTC) where they mean the same.

An action goal's trajectory is submitted to the node as a topic goal is (the same validation and
planning); its final event becomes the result: succeeded -> SUCCESSFUL; rejected -> INVALID_JOINTS,
OLD_HEADER_TIMESTAMP or INVALID_GOAL by the reason; a path or goal tolerance violated ->
PATH_TOLERANCE_VIOLATED / GOAL_TOLERANCE_VIOLATED (aborted, the joints brake to rest); preempted
by a newer goal of any entry point -> aborted; a cancel -> the joints brake, then CANCELED.
error_string is the reason code and the detail. Tolerances (rad, rad/s, rad/s^2; 0: not checked,
negative: none) are checked against the measured state when the node has robot feedback
(`joint_states_topic`), else against the setpoint, which is the plan: then they always hold.
"""

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectoryPoint

from .errors import GoalRejected
from .messages import duration_seconds, stamp_ns, time_message

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
JOINT_REASONS = ("unknown_joint", "duplicate_joint", "empty_joint_names", "partial_joints")
"""Rejections that JTC answers with INVALID_JOINTS."""


class ActionGoal:
    """One FollowJointTrajectory goal: its handle, its tolerances as per-joint arrays of the
    node's joints (inf: not checked), and the future its execute callback waits on."""

    def __init__(self, handle, path, goal, goal_time):
        self.handle = handle
        self.path = path            # (3, J): position, velocity, acceleration tolerances
        self.goal = goal            # (3, J)
        self.goal_time = goal_time  # s after the plan's end to be within `goal`
        self.info = None            # the node's GoalInfo
        self.done = Future()
        self.result = None

    def finish(self, event, message, values):
        """The node's final event of this goal (from the executor): the action's result."""
        if self.done.done():
            return
        self.result = (event, values.get("reason", ""), message)
        self.done.set_result(self.result)


class ControllerInterfaces:
    """The action, ~/controller_state and ~/query_state of a TrajectoryServer node."""

    def __init__(self, node, control):
        self._node = node
        self._control = control
        self._goals = []  # executing ActionGoals
        self._server = ActionServer(
            node, control.FollowJointTrajectory, "~/follow_joint_trajectory",
            self._execute, goal_callback=self._on_goal, handle_accepted_callback=self._accepted,
            cancel_callback=self._on_cancel)
        self.state_publisher = node.create_publisher(control.JointTrajectoryControllerState,
                                                     "~/controller_state", 10)
        node.create_service(control.QueryTrajectoryState, "~/query_state", self._on_query)
        node.create_timer(1.0 / node.get_parameter("action_monitor_rate").value,
                          self._monitor)
        node.create_timer(1.0 / node.get_parameter("state_publish_rate").value,
                          self._publish_state)

    # --- the action ------------------------------------------------------------------------

    def _on_goal(self, request):
        """Every goal is accepted here; the planner's verdict comes as its result."""
        return GoalResponse.ACCEPT

    def _accepted(self, handle):
        """Tolerances read, the trajectory submitted to the node; then executing."""
        request = handle.request
        try:
            path = self._tolerances(request.path_tolerance, "path_tolerance")
            goal = self._tolerances(request.goal_tolerance, "goal_tolerance")
            goal_time = duration_seconds(request.goal_time_tolerance, "goal_time_tolerance")
            if request.multi_dof_trajectory.points:
                raise GoalRejected("invalid_input", "multi_dof_trajectory: not supported (send "
                                                    "Cartesian goals on ~/cartesian_trajectory)")
        except GoalRejected as rejection:
            action = ActionGoal(handle, None, None, 0.0)
            action.finish("rejected", rejection.detail, {"reason": rejection.reason})
        else:
            if goal_time <= 0:
                goal_time = self._node.get_parameter("goal_time_tolerance").value
            action = ActionGoal(handle, path, goal, goal_time)
            action.info = self._node.submit(request.trajectory, action=action,
                                            tag=f"action:{bytes(handle.goal_id.uuid).hex()}")
        handle.action = action
        self._goals.append(action)
        handle.execute()

    async def _execute(self, handle):
        action = handle.action
        event, reason, message = await action.done
        if action in self._goals:
            self._goals.remove(action)
        result = self._control.FollowJointTrajectory.Result()
        codes = self._control.FollowJointTrajectory.Result
        result.error_string = f"{reason}: {message}" if reason else message
        if event == "succeeded":
            result.error_code = codes.SUCCESSFUL
            handle.succeed()
        elif event == "canceled" and handle.is_cancel_requested:
            result.error_code = codes.SUCCESSFUL
            handle.canceled()
        else:
            result.error_code = {"path_tolerance": codes.PATH_TOLERANCE_VIOLATED,
                                 "tracking_error": codes.PATH_TOLERANCE_VIOLATED,
                                 "goal_tolerance": codes.GOAL_TOLERANCE_VIOLATED,
                                 "ends_in_past": codes.OLD_HEADER_TIMESTAMP}.get(
                reason, codes.INVALID_JOINTS if reason in JOINT_REASONS else codes.INVALID_GOAL)
            if not result.error_string.startswith(reason or event):
                result.error_string = f"{event}: {result.error_string}"
            handle.abort()
        return result

    def _on_cancel(self, handle):
        """Cancel brakes to rest within the limits; the goal then ends CANCELED."""
        action = getattr(handle, "action", None)
        if action is None or action.info is None:
            return CancelResponse.REJECT if action is None else CancelResponse.ACCEPT
        self._node.stop_goal(action.info, "canceled", WARN,
                             "canceled by its action client: braking to rest")
        return CancelResponse.ACCEPT

    def _tolerances(self, tolerances, field):
        """JointTolerance[] -> (3, J) array of the node's joints: position, velocity,
        acceleration; inf where not checked (0: the default, none; negative: none)."""
        names = self._node.joint_names
        table = np.full((3, len(names)), math.inf)
        for i, tolerance in enumerate(tolerances):
            if tolerance.name not in names:
                raise GoalRejected("unknown_joint", f"{field}[{i}].name: unknown joint "
                                                    f"{tolerance.name!r}")
            values = (tolerance.position, tolerance.velocity, tolerance.acceleration)
            if not all(math.isfinite(v) for v in values):
                raise GoalRejected("not_finite", f"{field}[{i}] ({tolerance.name}): "
                                                 f"{values} is not finite")
            k = names.index(tolerance.name)
            table[:, k] = [v if v > 0 else math.inf for v in values]
        return table

    # --- monitoring: feedback, tolerances ----------------------------------------------------

    def _monitor(self):
        """At action_monitor_rate: each executing goal's tolerances, and its feedback."""
        for action, now_ns, desired, actual in self._running():
            feedback = self._control.FollowJointTrajectory.Feedback()
            feedback.header.stamp = time_message(now_ns)
            feedback.joint_names = list(self._node.joint_names)
            feedback.desired = _point(desired)
            feedback.actual = _point(actual)
            feedback.error = _point([d - a for d, a in zip(desired, actual)])
            action.handle.publish_feedback(feedback)

    def on_measured(self):
        """A new measured state: check the tolerances of the goals that run."""
        self._running()

    def _running(self):
        """Check the tolerances of each executing goal; [(action, now_ns, desired, actual)]
        for those that run: desired is the setpoint now, actual the measured state (or the
        setpoint, without robot feedback)."""
        now_ns = self._node.now_ns()
        desired = self._node.state_at(now_ns)
        if desired is None:
            return []
        actual = self._node.actual_state(desired)
        running = []
        for action in list(self._goals):
            if action.info is not None and not action.info.final:
                self.check(action, desired, actual, now_ns)
                running.append((action, now_ns, desired, actual))
        return running

    def check(self, action, desired, actual, now_ns):
        """Path tolerance while the goal runs; goal tolerance once its plan has ended, for up
        to goal_time past the end (then GOAL_TOLERANCE_VIOLATED)."""
        node, info = self._node, action.info
        error = np.abs(np.array(desired) - np.array(actual))
        if node.is_settling(info):
            over = error > action.goal
            if not over.any():
                node.stop_goal(info, "succeeded", OK, "goal reached within goal_tolerance")
            elif node.seconds(now_ns) > info.end + action.goal_time:
                node.stop_goal(info, "aborted", ERROR, _violation(
                    "goal_tolerance", over, error, action.goal, node.joint_names),
                    reason="goal_tolerance")
        elif node.is_running(info):
            over = error > action.path
            if over.any():
                node.stop_goal(info, "aborted", ERROR, _violation(
                    "path_tolerance", over, error, action.path, node.joint_names),
                    reason="path_tolerance")

    # --- controller state, query ----------------------------------------------------------

    def _publish_state(self):
        now_ns = self._node.now_ns()
        reference = self._node.state_at(now_ns)
        if reference is None:
            return
        feedback = self._node.actual_state(reference)
        msg = self._control.JointTrajectoryControllerState()
        msg.header.stamp = time_message(now_ns)
        msg.joint_names = list(self._node.joint_names)
        msg.reference = _point(reference)
        msg.feedback = _point(feedback)
        msg.error = _point([r - f for r, f in zip(reference, feedback)])
        msg.output = _point(reference)
        msg.speed_scaling_factor = 1.0
        self._node.publish(self.state_publisher, msg)

    def _on_query(self, request, response):
        """The plan's state at request.time (ROS clock): what the stream sends then."""
        state = self._node.state_at(stamp_ns(request.time))
        if state is None:
            response.success, response.message = False, self._node.no_state
            return response
        response.success = True
        response.name = list(self._node.joint_names)
        response.position, response.velocity, response.acceleration = (
            [float(x) for x in values] for values in state)
        return response


def _point(state):
    """(q, qd, qdd) -> JointTrajectoryPoint."""
    q, qd, qdd = state
    return JointTrajectoryPoint(positions=[float(x) for x in q],
                                velocities=[float(x) for x in qd],
                                accelerations=[float(x) for x in qdd])


def _violation(name, over, error, tolerance, joints):
    """Which joint and quantity broke a tolerance, with the values."""
    kind, k = (int(x) for x in np.argwhere(over)[0])
    quantity, unit = (("position", "rad"), ("velocity", "rad/s"),
                      ("acceleration", "rad/s^2"))[kind]
    return (f"{name} violated: joint {joints[k]} {quantity} error {error[kind, k]:.6g} {unit} > "
            f"{tolerance[kind, k]:.6g} {unit}")
