"""The exceptions of the numerical core and the one table of rejection reasons.

Every goal the node refuses carries one of the codes in `REASONS` as its `reason` (on ~/status,
in the log, and in a FollowJointTrajectory result's error_string); the README's list is tested
against this table. No ROS imports.
"""

REASONS = {
    # the message's shape and values
    "no_points": "the goal has no points (or poses)",
    "empty_joint_names": "joint_names is empty",
    "unknown_joint": "a joint name the node does not drive",
    "duplicate_joint": "a joint named twice",
    "positions_length": "a point's positions do not match joint_names",
    "velocities_length": "a point's velocities do not match joint_names, or only some points have them",
    "accelerations_length": "a point's accelerations do not match joint_names, or only some points have them",
    "not_finite": "a NaN or infinite number",
    "invalid_input": "a field the node cannot use (named in detail)",
    "negative_time": "a time_from_start below 0",
    "time_not_increasing": "times that do not increase strictly, by at least 1 ns",
    "too_many_points": "more points than max_points (a pass_through Cartesian goal: than 100)",
    "ends_in_past": "header.stamp + time_from_start is already past",
    "start_mismatch": "a first point at time 0 that is not the current state within goal_position_tolerance",
    # the robot's limits
    "position_limit": "a knot, or the trajectory between knots, outside the joint position limits",
    "velocity_limit": "a velocity above max_velocity (on_limit: reject; or a Cartesian path that stretching time did not fit)",
    "acceleration_limit": "an acceleration above max_acceleration (on_limit: reject; or a Cartesian path that stretching time did not fit)",
    "infeasible_blend": "LSPB blends that do not fit the given times at the blend acceleration",
    "jerk_limit": "a segment too short for max_jerk (Cartesian: max_linear_jerk, max_angular_jerk) at its given time, or a Cartesian path whose joints need more than max_jerk (jerk_limited, on_limit: reject)",
    "missing_limit": "times from the limits without a velocity or acceleration limit",
    "too_long": "a plan (brakes included) longer than max_duration, or a goal that cannot be done within it (a jerk_limited segment: ruckig's 7600 s)",
    "nonzero_end_velocity": "a last point with a non-zero velocity or acceleration (allow_nonzero_velocity_at_trajectory_end is false)",
    "start_state": "no plan starts from the moving state within the limits (the node brakes first)",
    "no_profile": "the jerk-limited planner (ruckig) found no profile for a segment, e.g. with extreme limits (named in detail)",
    # Cartesian goals
    "unknown_frame": "a tip or base frame that is not in the robot model",
    "frame_not_fixed": "a base frame that moves with the joints",
    "quaternion_not_unit": "an orientation quaternion whose norm is not 1",
    "unreachable": "a pose beyond the arm's reach, or one the IK cannot reach within its tolerances",
    "singularity": "a path through a singular configuration (below singularity_threshold)",
    "joint_jump": "a joint change above max_joint_step between samples",
    # the node and the robot
    "partial_joints": "a goal that leaves joints out while allow_partial_joints_goal is false",
    "no_state": "robot feedback is on and no measured joint state has arrived yet",
    "tracking_error": "(aborted) the measured position fell behind the setpoint by more than max_tracking_error",
    "path_tolerance": "(aborted) a FollowJointTrajectory goal's path_tolerance was violated",
    "goal_tolerance": "(aborted) the goal_tolerance did not hold within goal_time_tolerance of the end",
    "busy": "the stream moved on before the plan was ready, again and again",
    "internal": "a fault of the node's own while planning (a bug: please report it)",
}
"""reason code -> what it means. `internal` is never the answer to input a user can send."""


class TrajectoryError(ValueError):
    """A goal that cannot be planned.

    The message names the field, the knot or segment index, the joint and the value that failed.
    The same facts are kept as attributes so that the node can report them on its status topic:
    ``reason`` (a code of `REASONS`, such as ``"velocity_limit"``), ``field``, ``index``,
    ``joint``, ``value`` and ``limit`` (``None`` where they do not apply).
    """

    def __init__(self, message, *, reason="invalid_input", field=None, index=None,
                 joint=None, value=None, limit=None):
        super().__init__(message)
        self.reason = reason
        self.field = field
        self.index = index
        self.joint = joint
        self.value = value
        self.limit = limit


class GoalRejected(Exception):
    """A goal that cannot be executed: `reason` is a code of `REASONS`, `detail` names the
    field, index, joint, value and limit."""

    def __init__(self, reason, detail):
        super().__init__(detail)
        self.reason = reason
        self.detail = detail
