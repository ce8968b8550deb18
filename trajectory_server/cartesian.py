"""Cartesian goals: the end effector on straight lines between poses, the lecture's "trajectory in
the operational space" (calculate the path, assign the time, discretize, solve the inverse
kinematics at each step), with unreachable poses, singularities, sudden joint changes and joint
limits caught before anything is returned. numpy and pinocchio (with eigenpy, pinocchio's own
Eigen binding, for the SVD); no ROS. Metres, radians, seconds. Poses are (position xyz,
quaternion xyzw) in `base_frame` (empty: the model's root).

Path
----
Between consecutive poses (p_i, R_i) and (p_i+1, R_i+1), with one s in [0, 1] for both:

    p(s) = p_i + s dp_i,   R(s) = R_i exp3(s w_i),   dp_i = p_i+1 - p_i,   w_i = log3(R_i^T R_i+1):

a straight line and the shortest rotation (pinocchio's SO(3) exp3/log3; the SE(3) log/exp, as in
``pinocchio.SE3.Interpolate``, is a screw motion whose position leaves the line). A path of M
segments is parametrized by one progress s_i(t) in [0, 1] per segment:

    p = p_0 + sum_i s_i dp_i,   R = R_b prod_{i >= b, s_i > 0} exp3(s_i w_i),

b the first unfinished segment. While one s_i moves, this is the segment formula above.

Time law
--------
Each s_i(t) comes from `interpolation.plan` (``interpolator``: linear, cubic, spline, quintic,
lspb, jerk_limited) as a one-joint move 0 -> 1 under the limits the Cartesian ones put on it, with
L_i = |dp_i| metres and theta_i = |w_i| radians:

    |ds/dt| <= min(v_lin / L_i, v_ang / theta_i),   |d2s/dt2| <= min(a_lin / L_i, a_ang / theta_i),
    |d3s/dt3| <= min(j_lin / L_i, j_ang / theta_i)  (jerk_limited),

so with times from the limits the slower of translation and rotation sets each segment's duration
(LSPB: accelerate, cruise at the binding limit, decelerate; jerk_limited: ruckig's time-optimal
profile). On a line the tip's velocity, acceleration and jerk are dp_i times those of s, and its
angular ones w_i times them (one axis), so the tip keeps the Cartesian limits exactly. Given
times that are too short are stretched uniformly (``on_limit="scale"``) or rejected
(``"reject"``, naming the Cartesian limit that binds), as for joint goals.

* Via poses: the segments run one after the other, each rest-to-rest, so the arm stops at every
  via pose (a corner cannot be passed at speed on straight lines).
* ``pass_through`` with lspb: the lecture's pseudo via points, in the operational space. Each via
  pose k (at t_k) is replaced by the pseudo via poses (p_k -/+ v_k d_k, R_k exp3(-/+ w_k d_k)) at
  t_k -/+ d_k, where (v_k, w_k) is the mean of the neighbouring segment velocities (dp/T, and w/T
  in the frame of pose k) and d_k = `lspb.PSEUDO_VIA_FRACTION` times the shorter neighbouring
  duration. One LSPB plan then drives all segments, one progress joint each: at every pseudo via
  pose the segment that ends and the one that starts blend (both s move, the path rounds that
  corner), and the straight part between the two pseudo via poses passes through pose k exactly
  at t_k. Its blends must leave t_k free; where they don't, time is stretched (or rejected). The
  Cartesian limits bound each segment; inside a blend the tip velocity is the sum of two
  segments' velocities. Other interpolators stop at every via pose (pass_through is for lspb, as
  for joint goals).

Inverse kinematics
------------------
At every sample (t = k / rate_hz, plus each pose's time), damped least squares on the 6 x n frame
Jacobian J in LOCAL_WORLD_ALIGNED (rows: the velocity of the frame origin and the angular
velocity, both in world axes), with the error e = (p* - p, log3(R* R^T)) in the same axes. The
step dq = (J^T J + lambda^2 I)^-1 J^T e = V diag(s_j / (s_j^2 + lambda^2)) U^T e is the
least-squares solution of the stacked system [J; lambda I] dq = [e; 0]. One SVD per iteration, of
that stacked (6+n) x n matrix (Eigen's JacobiSVD via eigenpy), gives the step (its solve) and the
singularity measure: its singular values are sqrt(s_j^2 + lambda^2) with the same right singular
vectors as J (plus lambda for the n - 6 null directions), so min_j s_j = sqrt(sv_6^2 - lambda^2).
Warm start: sample k begins one step from sample k-1's solution with sample k-1's factorization,
toward target k (k-1's residual plus the Cartesian increment); so a sample usually costs one
kinematics pass, one Jacobian and one SVD. Joints are clipped to their position limits after every
step. The first sample is the start configuration. Arm joints the goal does not drive stay at the
robot's home; fingers mid-range (`Robot.configuration`).

Checks
------
Before anything is solved: at most ``max_points`` poses (``pass_through``: at most
PASS_THROUGH_MAX_POSES), times as for joint goals (steps of at least 1 ns, the last within
``max_duration``: ``too_long``), and every pose within the arm's reach (``_Arm.check_reach``:
``unreachable`` whatever the timing). A time law longer than ``max_duration`` is ``too_long``
before its samples are made, so at most max_duration / sample_period of them (plus the poses) are
solved, each from the segment it is on (`_Progress`): the work is linear in the poses.

Walking along the samples, the first that fails gives the reason; at one sample in this order:
``unreachable`` (no convergence within MAX_IK_ITERATIONS), ``singularity`` (min_j s_j <
singularity_threshold), ``joint_jump`` (a joint moves more than max_joint_step between samples,
whatever on_limit says). Then the joint velocity and acceleration limits on the samples' finite
differences, and with jerk_limited and a joint jerk limit (``Limits.jerk``) the jerk, as the
stream's check estimates it (`_jerks`): ``on_limit="scale"`` stretches the time law uniformly
(q(s(t / k)): velocities 1/k, accelerations 1/k^2, jerks 1/k^3) and solves again (up to
_MAX_STRETCHES times, then as ``"reject"``: the samples move with the stretch, so the IK's
finite differences need not shrink with it), ``"reject"`` raises ``velocity_limit``,
``acceleration_limit`` or ``jerk_limit`` (linear, whose velocity jumps by design, has no
acceleration check, as for joint goals). Input errors: ``unknown_frame``, ``frame_not_fixed``
(a base frame that moves with the joints), ``not_finite``, ``quaternion_not_unit`` (|q| - 1
beyond 1e-6), ``invalid_input``, ``no_points``, ``negative_time``, ``time_not_increasing``, and
``start_mismatch`` for a first pose at time 0 that is not the current tip pose within the IK
tolerances (q and -q are the same rotation: poses are compared as rotation matrices).
"""

from dataclasses import dataclass
from typing import NamedTuple

import eigenpy
import numpy as np
import pinocchio

from .bounds import check_bounds, check_times
from .errors import GoalRejected, TrajectoryError
from .interpolation import METHODS, MIN_SEGMENT_DURATION, plan
from .jerk import rest_to_rest_duration
from .lspb import PSEUDO_VIA_FRACTION, blends
from .limits import Limits
from .motion import Motion, Part, brake, check_motion_duration
from .polynomial import PiecewisePolynomial, hermite_segments, time_coefficients

__all__ = ["CartesianSettings", "CartesianTrajectory", "plan_cartesian_goal",
           "plan_cartesian_motion", "tip_pose",
           "DAMPING", "MAX_IK_ITERATIONS"]

DAMPING = 1e-3
"""lambda of the damped least squares. Where s_j >= the default singularity threshold 0.01, it
shortens a step by at most lambda^2 / s_j^2 = 1 %; at a singularity it bounds |dq| by |e| /
(2 lambda)."""
MAX_IK_ITERATIONS = 30
"""Iterations per sample before a pose counts as unreachable (a warm start usually needs one)."""
UNIT_QUATERNION_TOLERANCE = 1e-6
_LIMIT_TOLERANCE = 1e-9          # relative, on the finite-difference joint limit checks
_STRETCH_MARGIN = 1e-3           # relative, added to a joint-limit stretch (the grid moves)
_MAX_STRETCHES = 8
PASS_THROUGH_MAX_POSES = 100
"""The most poses a pass_through goal may have: its time law is one LSPB over all segments at
once (a segment is a joint of it), so its work grows with the square of their number (100 poses
take ~0.2 s, 300 ~2 s, 1000 ~20 s and 2 GB)."""
CARTESIAN_LIMITS = tuple(f"max_{kind}_{quantity}" for kind in ("linear", "angular")
                         for quantity in ("velocity", "acceleration", "jerk"))
"""The CartesianSettings fields that bound the tip: m/s^n (linear), rad/s^n (angular)."""
_PROGRESS_LIMIT_CEILING = 1e6
"""On a retry of a jerk_limited progress law that ruckig found no profile for (`_progress_law`):
the largest velocity, acceleration and jerk limit given to it, in time units of the segment's
duration (in which a profile 0 -> 1 at the jerk limit alone needs 2, 8 and 32)."""
_SVD_OPTIONS = int(eigenpy.DecompositionOptions.ComputeThinU) | int(
    eigenpy.DecompositionOptions.ComputeThinV)


@dataclass(frozen=True)
class CartesianSettings:
    """How Cartesian goals are planned (the node's parameters). The Cartesian limit defaults are
    deliberately gentle; the jerk ones are Franka's Cartesian jerk limits scaled as the
    acceleration ones are scaled from Franka's (6500 m/s^3 / 13, 12500 rad/s^3 * 4 / 25: the
    acceleration ramps in a / j = 2 ms, as under Franka's). The IK tolerances and the
    singularity threshold are the README's."""
    interpolator: str = "quintic"
    pass_through: bool = False              # lspb: pseudo via poses, every pose reached at its time
    on_limit: str = "scale"                 # "scale" or "reject"
    max_linear_velocity: float = 0.25       # m/s
    max_linear_acceleration: float = 1.0    # m/s^2
    max_angular_velocity: float = 1.0       # rad/s
    max_angular_acceleration: float = 4.0   # rad/s^2
    max_linear_jerk: float = 500.0          # m/s^3 (jerk_limited)
    max_angular_jerk: float = 2000.0        # rad/s^3 (jerk_limited)
    ik_position_tolerance: float = 1e-4     # m
    ik_orientation_tolerance: float = 1e-3  # rad
    singularity_threshold: float = 0.01     # smallest singular value of the 6 x n Jacobian
    max_joint_step: float = 0.1             # rad per sample; well above max_velocity / rate_hz
    max_points: int = 10_000                # poses per goal
    max_duration: float = 600.0             # s: bounds the IK samples, max_duration / period

    def __post_init__(self):
        check_bounds(self)
        if self.interpolator not in METHODS:
            raise ValueError(f"interpolator: {self.interpolator!r} is not one of "
                             f"{', '.join(METHODS)}")
        if self.on_limit not in ("scale", "reject"):
            raise ValueError(f"on_limit: {self.on_limit!r} is neither 'scale' nor 'reject'")
        for name in CARTESIAN_LIMITS + ("ik_position_tolerance", "ik_orientation_tolerance",
                                        "max_joint_step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: {getattr(self, name)} must be positive")
        if not self.singularity_threshold >= 0:
            raise ValueError(f"singularity_threshold: {self.singularity_threshold} must be >= 0")
        if self.interpolator == "jerk_limited":
            for name in CARTESIAN_LIMITS:
                if not getattr(self, name) < np.inf:
                    raise ValueError(f"{name}: {getattr(self, name)}: jerk_limited needs finite "
                                     f"Cartesian limits")


class CartesianTrajectory:
    """The solved joint samples of a Cartesian goal; the node streams it like
    `interpolation.Trajectory` (duration, sample, knot_times, knot_positions, time_scale, method).

    times (K,) s: the samples; positions (K, J) rad: the IK solutions there; velocities (K, J)
    rad/s: central finite differences (0 where the time law rests). Between samples the
    cubic Hermite through both, so ``sample(times)`` returns the IK solutions exactly.
    target_positions (K, 3) m and target_rotations (K, 3, 3): the commanded path at the samples;
    tip_positions, tip_rotations: forward kinematics of the solutions; both in the base frame.
    smallest_singular_values (K,): the singularity measure at each sample. knot_times (N, J) s and
    knot_positions (N, J) rad: the poses (the start first) and the solutions there.
    """

    def __init__(self, method, times, positions, velocities, knot_index, time_scale, targets,
                 tips, smallest_singular_values):
        self.method = method
        self.times, self.positions, self.velocities = times, positions, velocities
        self.target_positions, self.target_rotations = targets
        self.tip_positions, self.tip_rotations = tips
        self.smallest_singular_values = smallest_singular_values
        self.time_scale = time_scale
        self.duration = float(times[-1])
        joints = positions.shape[1]
        self.knot_times = np.repeat(times[knot_index, None], joints, axis=1)
        self.knot_positions = positions[knot_index]
        h = np.diff(times)[:, None]
        unit = hermite_segments(3, positions, velocities, h)
        coefficients = time_coefficients(unit, h, velocities[:-1])
        self._polynomial = PiecewisePolynomial(times, coefficients, positions[-1])

    def sample(self, t):
        """Position, velocity and acceleration at times t (K,) seconds, each (K, J): the cubic
        Hermite through the samples; before 0 the start, after `duration` the end at rest."""
        out = self._polynomial.sample(np.atleast_1d(np.asarray(t, dtype=float)))
        return out[:, 0], out[:, 1], out[:, 2]


def tip_pose(robot, positions, frame="", base_frame="", joint_index=None):
    """Forward kinematics: (position (3,) m, quaternion xyzw (4,)) of `frame` (empty: the robot's
    tip frame) in `base_frame` (empty: the model's root), for arm positions (J,) rad of the joints
    `joint_index` (indices into robot.joint_names; None: all, in order; the others at home)."""
    arm = _Arm(robot, joint_index, frame, base_frame)
    position, rotation = arm.placement(_vector(positions, len(arm.joint_index), "positions"))
    base_position, base_rotation = arm.to_base(position[None], rotation[None])
    return base_position[0], pinocchio.Quaternion(base_rotation[0]).coeffs().copy()


def plan_cartesian_goal(robot, joint_index, start_positions, poses, times=None, frame="",
                        base_frame="", limits=None, settings=CartesianSettings(),
                        sample_period=0.01):
    """The joint trajectory that moves `frame` (empty: robot.tip_frame) through `poses` on
    straight lines, solved by IK at every sample; see the module docstring. Raises GoalRejected.

    joint_index (J,): the arm joints driven, as indices into robot.joint_names (None: all);
    start_positions (J,) rad: where they are. poses: (position xyz m, quaternion xyzw) pairs in
    `base_frame` (empty: the model's root). times (N,) s: time_from_start of each pose; None or all
    0: from the Cartesian limits; a first pose at 0 must be the current tip pose. limits: the
    driven joints' `motion.Limits` (None: the robot's). sample_period: seconds, 1 / rate_hz.
    """
    arm, goal_positions, goal_rotations, goal_times = check_cartesian_goal(
        robot, joint_index, poses, times, frame, base_frame, settings)
    index = arm.joint_index
    if limits is None:
        limits = Limits(robot.lower[index], robot.upper[index], robot.max_velocity[index],
                        robot.max_acceleration[index], robot.max_jerk[index])
    start = _vector(start_positions, len(index), "start_positions")
    if np.any((start < limits.lower) | (start > limits.upper)):
        j = int(np.argmax((start < limits.lower) | (start > limits.upper)))
        raise GoalRejected("position_limit", f"start_positions: joint {arm.joint_names[j]} at "
                                             f"{start[j]:.6g} rad is outside its limits "
                                             f"{limits.lower[j]:.6g}..{limits.upper[j]:.6g} rad")
    if not sample_period > 0:
        raise GoalRejected("invalid_input", f"sample_period: {sample_period} s must be positive")
    start_position, start_rotation = arm.placement(start)
    if goal_times is not None and goal_times[0] == 0.0:
        _check_start(arm, start_position, start_rotation, goal_positions[0], goal_rotations[0],
                     settings)
        goal_positions, goal_rotations = goal_positions[1:], goal_rotations[1:]
        goal_times = goal_times[1:]
    path = _Path(np.vstack([start_position[None], goal_positions]),
                 np.concatenate([start_rotation[None], goal_rotations]))
    path, law = _time_law(path, None if goal_times is None else np.diff(goal_times, prepend=0.0),
                          settings, arm)
    return _solve(arm, path, law, start, limits, settings, sample_period)


def check_cartesian_goal(robot, joint_index, poses, times, frame, base_frame, settings):
    """What can be checked of a Cartesian goal without planning it: the frames, the count of
    poses, each pose, the times, the reach. Returns the _Arm, the poses' positions (N, 3) m and
    rotations (N, 3, 3) in the model's root frame, and the times (or None: from the limits);
    raises GoalRejected. The node checks goals superseded before planning this way too."""
    arm = _Arm(robot, joint_index, frame, base_frame)
    if len(poses) > settings.max_points:
        raise GoalRejected("too_many_points", f"poses: {len(poses)} poses, more than max_points "
                                              f"{settings.max_points}")
    if settings.pass_through and settings.interpolator == "lspb" and \
            len(poses) > PASS_THROUGH_MAX_POSES:
        raise GoalRejected("too_many_points", f"poses: {len(poses)} poses with pass_through, "
                                              f"more than {PASS_THROUGH_MAX_POSES} (its time law "
                                              f"couples every segment)")
    positions, rotations = arm.to_world(*_goal_poses(poses))
    goal_times = _goal_times(times, len(positions), settings)
    arm.check_reach(positions, rotations, settings)
    return arm, positions, rotations, goal_times


def _check_duration(duration, time_scale, settings):
    """A time law longer than max_duration (s) is too long: checked before its samples are
    made, so that their number stays within max_duration / sample_period (plus the poses)."""
    if not duration <= settings.max_duration:
        raise GoalRejected("too_long", f"the Cartesian path lasts {duration:.6g} s"
                                       + (f" (time stretched {time_scale:.4g}x to fit the limits)"
                                          if time_scale > 1 else "")
                                       + f", more than max_duration {settings.max_duration:g} s")


# --- robot ---------------------------------------------------------------------------------------

class _Arm:
    """The kinematics the solver needs: the tip and base frames, where the driven joints sit in q
    and v, and a configuration buffer with every other joint at rest."""

    def __init__(self, robot, joint_index, frame, base_frame):
        model = robot.model
        frame = frame or robot.tip_frame
        for field, name in (("frame", frame), ("base_frame", base_frame)):
            if name and not model.existFrame(name):
                raise GoalRejected("unknown_frame", f"{field}: no frame {name!r} in the model of "
                                                    f"{robot.name}")
        self.model, self.data = model, model.createData()
        self.tip_id, self.tip_name = model.getFrameId(frame), frame
        self.base_frame = base_frame or model.frames[0].name
        self.joint_index = np.arange(len(robot.joint_names)) if joint_index is None else \
            np.asarray(joint_index, dtype=int)
        self.joint_names = [robot.joint_names[i] for i in self.joint_index]
        self.joint_ids = [model.getJointId(name) for name in self.joint_names]
        joints = [model.joints[joint_id] for joint_id in self.joint_ids]
        self.q = robot.configuration(robot.home)
        self.q_index = np.array([joint.idx_q for joint in joints], dtype=int)
        self.continuous = np.array([joint.nq == 2 for joint in joints], dtype=bool)
        self._plain = np.flatnonzero(~self.continuous)
        self._angles = np.flatnonzero(self.continuous)
        self._plain_q, self._angles_q = self.q_index[self._plain], self.q_index[self._angles]
        v_index = np.array([joint.idx_v for joint in joints], dtype=int)
        contiguous = len(v_index) and np.all(np.diff(v_index) == 1)
        self.v_columns = slice(v_index[0], v_index[-1] + 1) if contiguous else v_index
        base = model.getFrameId(self.base_frame)
        if model.frames[base].parentJoint != 0:
            raise GoalRejected("frame_not_fixed", f"base_frame: {base_frame!r} moves with joint "
                                                  f"{model.names[model.frames[base].parentJoint]}"
                                                  f"; poses need a frame fixed in the model")
        pinocchio.framesForwardKinematics(model, self.data, self.q)
        self.base_position = self.data.oMf[base].translation.copy()
        self.base_rotation = self.data.oMf[base].rotation.copy()
        self.reach_joint, self.reach_center, self.reach = self._reach()

    def _reach(self):
        """(name, origin (3,) m, radius m) of a ball that holds the tip frame for every value of
        the driven joints: the origin of the first driven joint on the tip's chain (the joints
        before it stay at home), and the sum of the translations of the joint placements after
        it and of the tip frame's own placement, plus the travel of prismatic joints (a chain of
        rotations cannot reach farther than its links laid end to end). No driven joint on the
        chain: None (the tip does not move); a joint that is neither revolute nor prismatic:
        radius inf."""
        model, data = self.model, self.data
        frame = model.frames[self.tip_id]
        chain = list(model.supports[frame.parentJoint])[1:]  # from the root, without universe
        driven_ids = set(self.joint_ids)
        driven = [joint_id in driven_ids for joint_id in chain]
        if not any(driven):
            return None, None, None
        first = driven.index(True)
        joint_id = chain[first]
        center = (data.oMi[model.parents[joint_id]] * model.jointPlacements[joint_id]).translation
        radius = float(np.linalg.norm(frame.placement.translation))
        for k, joint_id in enumerate(chain[first:]):
            if k:
                radius += float(np.linalg.norm(model.jointPlacements[joint_id].translation))
            kind = model.joints[joint_id].shortname()
            if kind.startswith("JointModelP") and kind != "JointModelPlanar":  # prismatic
                q = model.joints[joint_id].idx_q
                radius += max(abs(model.lowerPositionLimit[q]), abs(model.upperPositionLimit[q]))
            elif not kind.startswith("JointModelR"):
                radius = np.inf
        return model.names[chain[first]], center.copy(), radius

    def check_reach(self, positions, rotations, settings):
        """Poses (world, (N, 3) m) farther from the first driven joint than the arm reaches
        (`_reach`, plus ik_position_tolerance) are unreachable, whatever the timing."""
        if self.reach is None:
            return
        distance = np.linalg.norm(positions - self.reach_center, axis=1)
        far = distance > self.reach + settings.ik_position_tolerance
        if far.any():
            i = int(np.argmax(far))
            pose = _pose_text(self, positions[i], rotations[i])
            raise GoalRejected("unreachable", f"poses[{i}] ({pose}) is {distance[i]:.4g} m from "
                                              f"joint {self.reach_joint}, farther than the arm "
                                              f"reaches ({self.reach:.4g} m, its links to "
                                              f"{self.tip_name} laid end to end)")

    def set(self, positions):
        """Write arm positions (J,) rad into the configuration buffer q (continuous joints as cos,
        sin); returns q."""
        q = self.q
        q[self._plain_q] = positions[self._plain]
        angles = positions[self._angles]
        q[self._angles_q] = np.cos(angles)
        q[self._angles_q + 1] = np.sin(angles)
        return q

    def placement(self, positions):
        """World position (3,) m and rotation (3, 3) of the tip frame."""
        pinocchio.framesForwardKinematics(self.model, self.data, self.set(positions))
        placement = self.data.oMf[self.tip_id]
        return placement.translation.copy(), placement.rotation.copy()

    def to_world(self, positions, rotations):
        """Poses in the base frame (K, 3), (K, 3, 3) -> in the world."""
        return (positions @ self.base_rotation.T + self.base_position,
                self.base_rotation @ rotations)

    def to_base(self, positions, rotations):
        """Poses in the world (K, 3), (K, 3, 3) -> in the base frame."""
        return ((positions - self.base_position) @ self.base_rotation,
                self.base_rotation.T @ rotations)


def _vector(values, length, field):
    try:
        vector = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise GoalRejected("invalid_input", f"{field}: not a list of numbers") from None
    if vector.shape != (length,):
        raise GoalRejected("invalid_input", f"{field}: {vector.size} values for {length} joints")
    if not np.all(np.isfinite(vector)):
        raise GoalRejected("not_finite", f"{field}: {vector.tolist()} is not finite")
    return vector


# --- goal input ----------------------------------------------------------------------------------

def _goal_poses(poses):
    """(position xyz, quaternion xyzw) pairs -> positions (N, 3) m, rotations (N, 3, 3)."""
    if len(poses) == 0:
        raise GoalRejected("no_points", "poses is empty")
    positions = np.empty((len(poses), 3))
    rotations = np.empty((len(poses), 3, 3))
    for i, pose in enumerate(poses):
        try:
            position, quaternion = (np.array(part, dtype=float).reshape(-1) for part in pose)
        except (TypeError, ValueError):
            raise GoalRejected("invalid_input", f"poses[{i}]: expected (position xyz, quaternion "
                                                f"xyzw)") from None
        if position.shape != (3,) or quaternion.shape != (4,):
            raise GoalRejected("invalid_input", f"poses[{i}]: position has {position.size} values"
                                                f" (3 needed), quaternion {quaternion.size} (4)")
        for name, values in (("position", position), ("quaternion", quaternion)):
            if not np.all(np.isfinite(values)):
                raise GoalRejected("not_finite", f"poses[{i}].{name}: {values.tolist()} is not "
                                                 f"finite")
        norm = np.linalg.norm(quaternion)
        if abs(norm - 1.0) > UNIT_QUATERNION_TOLERANCE:
            raise GoalRejected("quaternion_not_unit",
                               f"poses[{i}].quaternion: {quaternion.tolist()} has norm "
                               f"{norm:.9g}, not 1 within {UNIT_QUATERNION_TOLERANCE:g}")
        x, y, z, w = quaternion / norm
        positions[i] = position
        rotations[i] = pinocchio.Quaternion(w, x, y, z).toRotationMatrix()
    return positions, rotations


def _goal_times(times, count, settings):
    """time_from_start (N,) s -> the array, or None when the timing comes from the limits; steps
    and the last time as for joint goals (`bounds.check_times`)."""
    if times is None:
        return None
    t = np.array(times, dtype=float).reshape(-1)
    if t.shape != (count,):
        raise GoalRejected("invalid_input", f"times: {t.size} values for {count} poses")
    if not np.all(np.isfinite(t)):
        i = int(np.argmax(~np.isfinite(t)))
        raise GoalRejected("not_finite", f"times[{i}]: {t[i]} is not finite")
    if np.any(t < 0):
        i = int(np.argmax(t < 0))
        raise GoalRejected("negative_time", f"times[{i}]: {t[i]:g} s is negative")
    if np.all(t == 0):
        return None
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 1
        raise GoalRejected("time_not_increasing", f"times[{i}]: {t[i]:g} s is not after "
                                                  f"times[{i - 1}] ({t[i - 1]:g} s)")
    if t[0] == 0 and count == 1:
        raise GoalRejected("time_not_increasing", "poses[0] at time 0 is the only pose: nothing "
                                                  "to move to")
    check_times(t, settings.max_duration, "times[{}]")
    return t


def _check_start(arm, position, rotation, goal_position, goal_rotation, settings):
    """A first pose at time 0 must be where the tip is, within the IK tolerances."""
    distance = np.linalg.norm(goal_position - position)
    angle = np.linalg.norm(pinocchio.log3(rotation.T @ goal_rotation))
    if distance > settings.ik_position_tolerance or angle > settings.ik_orientation_tolerance:
        raise GoalRejected(
            "start_mismatch", f"poses[0] at time 0 is {distance:.3g} m and {angle:.3g} rad from "
            f"the current tip pose {_pose_text(arm, position, rotation)} (ik_position_tolerance "
            f"{settings.ik_position_tolerance:g} m, ik_orientation_tolerance "
            f"{settings.ik_orientation_tolerance:g} rad); the node never jumps")


def _pose_text(arm, position, rotation):
    """A world pose as the user wrote it: in the base frame, p in m and q as xyzw."""
    p, r = arm.to_base(position[None], rotation[None])
    q = pinocchio.Quaternion(r[0]).coeffs()
    return (f"p = ({p[0, 0]:.4f}, {p[0, 1]:.4f}, {p[0, 2]:.4f}) m, q = ({q[0]:.4f}, {q[1]:.4f}, "
            f"{q[2]:.4f}, {q[3]:.4f}) in {arm.base_frame}")


# --- path ----------------------------------------------------------------------------------------

class _Path:
    """World poses (N, 3) m and (N, 3, 3) joined by segments: steps dp_i (metres), turns
    w_i = log3(R_i^T R_i+1) (radians, in the frame of pose i), world_turns R_i w_i."""

    def __init__(self, positions, rotations):
        self.positions, self.rotations = positions, rotations
        self.steps = np.diff(positions, axis=0)
        self.turns = np.array([pinocchio.log3(a.T @ b)
                               for a, b in zip(rotations[:-1], rotations[1:])]).reshape(-1, 3)
        self.world_turns = np.einsum("nij,nj->ni", rotations[:-1], self.turns)
        self.lengths = np.linalg.norm(self.steps, axis=1)
        self.angles = np.linalg.norm(self.turns, axis=1)

    def progress_limits(self, settings):
        """Per segment, the limits on ds/dt (1/s), d2s/dt2 (1/s^2) and d3s/dt3 (1/s^3) that the
        Cartesian limits impose, min(linear / L_i, angular / theta_i) (inf for a segment that
        does not move): the tip's linear and angular derivatives are L_i and theta_i times
        those of s (a straight line, and a rotation about one axis)."""
        with np.errstate(divide="ignore"):
            return tuple(np.minimum(getattr(settings, f"max_linear_{quantity}") / self.lengths,
                                    getattr(settings, f"max_angular_{quantity}") / self.angles)
                         for quantity in ("velocity", "acceleration", "jerk"))

    def at(self, progress):
        """`_Progress` of K samples -> world positions (K, 3), rotations (K, 3, 3) and the
        increments (K-1, 6) between consecutive samples (exact in position; in angle exact while
        one segment moves, first order in a blend: the warm start's prediction only). Each
        sample starts from the pose of its first unfinished segment b and adds the segments
        that move there: p_b + sum s_i dp_i, R_b prod exp3(s_i w_i); so the work is linear in
        the samples and the segments."""
        first = progress.finished
        positions = self.positions[first]
        rotations = self.rotations[first]
        turning = np.zeros((len(first) - 1, 3))
        for i, rows, s, _ in progress.moving:
            index = np.arange(rows.start, rows.stop)
            unfinished = first[rows] <= i
            positions[index[unfinished]] += s[unfinished, None] * self.steps[i]
            turned = unfinished & (s > 0)
            if turned.any():
                rotations[index[turned]] = rotations[index[turned]] @ np.array(
                    [pinocchio.exp3(x * self.turns[i]) for x in s[turned]])
            # s is 0 before these rows and 1 after them: how it rises from row - 1 to row
            rises = np.diff(s, prepend=0.0, append=1.0)
            pairs = np.arange(rows.start - 1, rows.stop)
            inside = (pairs >= 0) & (pairs < len(turning))
            turning[pairs[inside]] += rises[inside, None] * self.world_turns[i]
        increments = np.hstack([np.diff(positions, axis=0), turning])
        return positions, rotations, increments


# --- time law ------------------------------------------------------------------------------------

class _Progress(NamedTuple):
    """The progress of every segment at K sorted sample times, sparse: `finished` (K,) how many
    segments have s >= 1 there (the index of the first unfinished one); `moving`, in segment
    order, (segment i, rows (a slice), s (n,), ds/dt (n,)) over the rows where s_i may be
    neither 0 nor 1 (before them it is 0, after them 1, and ds/dt 0); `resting` (K,): ds/dt = 0
    for every segment."""
    finished: np.ndarray
    moving: list
    resting: np.ndarray


class _TimeLaw:
    """Progress of each segment in time: `parts` (start s, one-or-more-joint Trajectory, segment
    columns). knot_times (N,): when each pose is reached; time_scale: the stretch the Cartesian
    limits needed."""

    def __init__(self, segments, parts, knot_times, time_scale, method):
        self.segments, self.parts = segments, parts
        self.knot_times, self.time_scale, self.method = knot_times, time_scale, method
        self.duration = float(knot_times[-1])

    def progress(self, t):
        """t (K,) s, sorted -> `_Progress`. Each part is sampled only at the times where it
        runs, 0 < t - start < its duration (at or before its start s = 0, at or after its end
        s = 1, exactly), so the work is linear in K and the segments."""
        count = len(t)
        ends = np.zeros(count + 1, dtype=int)  # segments that end at each row, then summed
        finished = np.zeros(count, dtype=int)
        resting = np.ones(count, dtype=bool)
        moving = []
        for start, trajectory, columns in self.parts:
            lo = int(np.searchsorted(t, start, side="right"))
            hi = _first_at_or_after(t, start, trajectory.duration, lo)
            segments = np.arange(self.segments)[columns]
            ends[hi] += len(segments)
            if hi == lo:  # no sample while it runs
                continue
            rows = slice(lo, hi)
            s, velocity, _ = trajectory.sample(t[rows] - start)
            moving += [(i, rows, s[:, k], velocity[:, k]) for k, i in enumerate(segments)]
            finished[rows] += np.count_nonzero(s >= 1.0, axis=1)
            resting[rows] &= ~velocity.any(axis=1)
        finished += np.cumsum(ends[:-1])
        moving.sort(key=lambda entry: entry[0])
        return _Progress(finished, moving, resting)


def _first_at_or_after(t, start, duration, lo):
    """The first index k >= lo of the sorted times t (K,) with t[k] - start >= duration, as the
    subtraction rounds (monotone in t, so a binary search near start + duration finds it)."""
    k = max(int(np.searchsorted(t, start + duration)), lo)
    while k > lo and t[k - 1] - start >= duration:
        k -= 1
    while k < len(t) and t[k] - start < duration:
        k += 1
    return k


def _time_law(path, durations, settings, arm):
    """The path the time law drives (with pass_through, the one through the pseudo via poses)
    and the law: durations (M,) s given, or None (from the limits)."""
    method = settings.interpolator
    m = len(path.steps)
    pass_through = settings.pass_through and method == "lspb" and m > 1
    if pass_through and durations is not None:
        return _pass_through_law(path, durations, settings, arm)
    limits = np.stack(path.progress_limits(settings), axis=1)  # (M, 3): v, a, jerk of s
    plans = {}  # segments with the same duration and limits (evenly spaced poses) share a plan

    def segment(i, duration, on_limit):
        moving = np.isfinite(limits[i]).any()
        if duration is None and not moving:
            duration = MIN_SEGMENT_DURATION
        # A segment that does not move keeps the tip (and the joints) still whatever its law:
        # quintic, which needs no finite limit.
        law_method = method if moving or method != "jerk_limited" else "quintic"
        key = (duration, on_limit, law_method, *limits[i])
        if key not in plans:
            try:
                plans[key] = _progress_law(law_method, duration, limits[i], on_limit)
            except TrajectoryError as error:
                raise _limit_rejection(error, path, i, duration, settings, arm) from None
        return plans[key]

    laws = [segment(i, None if durations is None else durations[i], settings.on_limit)
            for i in range(m)]
    scale = 1.0 if durations is None else max(law.time_scale for law in laws)
    if scale > 1:  # stretch the given times uniformly, as joint goals do
        laws = [segment(i, durations[i] * scale, "scale") for i in range(m)]
    segment_durations = np.array([law.duration for law in laws])
    if pass_through:  # from the limits: the rest-to-rest durations, then fit the blends
        return _pass_through_law(path, segment_durations, settings, arm)
    knot_times = np.concatenate([[0.0], np.cumsum(segment_durations)])
    parts = [(knot_times[i], law, [i]) for i, law in enumerate(laws)]
    return path, _TimeLaw(m, parts, knot_times, scale, method)


def _progress_law(method, duration, limits, on_limit):
    """The progress 0 -> 1 of one segment in `duration` s (None: from the limits, and at least
    MIN_SEGMENT_DURATION, as every method's segments last) under the progress limits (3,)
    (velocity, acceleration, jerk; jerk for jerk_limited only). Where ruckig finds no profile
    (its numerics: e.g. a segment of a few micrometres, whose progress limits are ~1e4 times a
    centimetre's), it plans again in time units of the segment's duration c (the rest-to-rest
    optimum, or the given duration if longer), with the limits c^n times as large and none
    above _PROGRESS_LIMIT_CEILING: never faster than the limits allow, and slower than
    time-optimal only where a limit the profile hardly uses was lowered to that ceiling (by at
    most 0.2 % on 10,000 random segments)."""
    velocity, acceleration, jerk = limits
    extra = {"max_jerk": jerk} if method == "jerk_limited" else {}
    try:
        law = plan([0.0, 1.0], None if duration is None else [0.0, duration], method=method,
                   max_velocity=velocity, max_acceleration=acceleration, on_limit=on_limit,
                   **extra)
    except TrajectoryError as error:
        if error.reason != "no_profile":
            raise
        law = _rescaled_law(method, duration, limits, on_limit)
    if duration is None and law.duration < MIN_SEGMENT_DURATION:  # (ruckig's can be shorter)
        return _progress_law(method, MIN_SEGMENT_DURATION, limits, on_limit)
    return law


def _rescaled_law(method, duration, limits, on_limit):
    """`_progress_law` planned in time units of c seconds (its docstring): a _TimeScaled.
    Its TrajectoryError gives the shortest duration it allows (`limit`) in seconds."""
    unit = float(rest_to_rest_duration(1.0, *limits))
    unit = unit if duration is None else max(unit, duration)
    scaled = np.minimum(limits * unit ** np.arange(1, 4), _PROGRESS_LIMIT_CEILING)
    try:
        law = plan([0.0, 1.0], None if duration is None else [0.0, duration / unit],
                   method=method, max_velocity=scaled[0], max_acceleration=scaled[1],
                   max_jerk=scaled[2], on_limit=on_limit)
    except TrajectoryError as error:
        raise TrajectoryError(str(error), reason=error.reason, field=error.field,
                              index=error.index, joint=error.joint, value=duration,
                              limit=None if error.limit is None else error.limit * unit
                              ) from None
    return _TimeScaled(law, unit)


class _TimeScaled:
    """A one-joint trajectory planned in time units of `unit` seconds, sampled in seconds:
    s(t) = law(t / unit), ds/dt = law' / unit, d2s/dt2 = law'' / unit^2."""

    def __init__(self, law, unit):
        self.law, self.unit = law, unit
        self.duration = law.duration * unit
        self.time_scale = law.time_scale

    def sample(self, t):
        s, velocity, acceleration = self.law.sample(np.asarray(t) / self.unit)
        return s, velocity / self.unit, acceleration / self.unit ** 2


def _limit_rejection(error, path, i, duration, settings, arm):
    """A progress-law TrajectoryError in the words of the Cartesian limits."""
    where = f"segment {i} (to pose {_pose_text(arm, path.positions[i + 1], path.rotations[i + 1])})"
    if error.field == "times" and error.reason in ("velocity_limit", "acceleration_limit",
                                                   "jerk_limit"):
        # jerk_limited, on_limit='reject': ruckig's shortest duration, and the limit it reaches
        quantity = error.reason.removesuffix("_limit")
        name, limit, unit = _binding_limit(path, i, settings, quantity)
        return GoalRejected(error.reason, f"{where} in {duration:g} s cannot be met: the "
                                          f"Cartesian limits allow {error.limit:.6g} s at the "
                                          f"least (at {name} {limit:g} {unit}; "
                                          f"on_limit='{settings.on_limit}')")
    if error.field == "times":  # no stretch up to the planner's bound fits: its words
        return GoalRejected(error.reason, f"{where} in {duration:g} s: {error}")
    if error.reason in ("velocity_limit", "acceleration_limit"):
        kind = "velocity" if error.reason == "velocity_limit" else "acceleration"
        unit = "/s" if kind == "velocity" else "/s^2"
        needs = [(f"linear {kind}", error.value * path.lengths[i], "m" + unit,
                  getattr(settings, f"max_linear_{kind}")),
                 (f"angular {kind}", error.value * path.angles[i], "rad" + unit,
                  getattr(settings, f"max_angular_{kind}"))]
        over = [need for need in needs if need[1] > need[3]] or needs
        text = " and ".join(f"{name} {value:.4g} {unit_} over max_{name.replace(' ', '_')} "
                            f"{limit:g}" for name, value, unit_, limit in over)
        return GoalRejected(error.reason, f"{where} in {duration:g} s needs a peak {text} "
                                          f"(on_limit='{settings.on_limit}')")
    if error.reason == "infeasible_blend":
        return GoalRejected(error.reason, f"{where} in {duration:g} s: the lspb blends at "
                                          f"max_linear_acceleration "
                                          f"{settings.max_linear_acceleration:g} m/s^2 and "
                                          f"max_angular_acceleration "
                                          f"{settings.max_angular_acceleration:g} rad/s^2 do not "
                                          f"fit (on_limit='{settings.on_limit}')")
    return GoalRejected(error.reason, f"{where}: {error}")


def _binding_limit(path, i, settings, quantity):
    """The Cartesian limit that sets segment i's progress limit of `quantity` (velocity,
    acceleration or jerk): linear / L_i or angular / theta_i, the smaller. (name, value, unit)."""
    power = {"velocity": "/s", "acceleration": "/s^2", "jerk": "/s^3"}[quantity]
    linear, angular = (getattr(settings, f"max_{kind}_{quantity}") for kind in ("linear",
                                                                               "angular"))
    with np.errstate(divide="ignore"):
        if linear / path.lengths[i] <= angular / path.angles[i]:
            return f"max_linear_{quantity}", linear, "m" + power
    return f"max_angular_{quantity}", angular, "rad" + power


def _pass_through_law(path, durations, settings, arm):
    """The lecture's pseudo via points in the operational space (module docstring): the path
    through the pseudo via poses and its time law, one LSPB over all its segments, stretched
    uniformly until the limits hold and every via pose lies on a straight part."""
    knot_times = np.concatenate([[0.0], np.cumsum(durations)])
    before, after = durations[:-1, None], durations[1:, None]
    delta = PSEUDO_VIA_FRACTION * np.minimum(before, after)[:, 0]
    linear = 0.5 * (path.steps[:-1] / before + path.steps[1:] / after)
    angular = 0.5 * (path.turns[:-1] / before + path.turns[1:] / after)
    pseudo_positions, pseudo_rotations, pseudo_times = [path.positions[0]], \
        [path.rotations[0]], [0.0]
    for position, rotation, v, w, d, t in zip(path.positions[1:-1], path.rotations[1:-1],
                                              linear, angular, delta, knot_times[1:-1]):
        pseudo_positions += [position - v * d, position + v * d]
        pseudo_rotations += [rotation @ pinocchio.exp3(-w * d), rotation @ pinocchio.exp3(w * d)]
        pseudo_times += [t - d, t + d]
    pseudo = _Path(np.array(pseudo_positions + [path.positions[-1]]),
                   np.array(pseudo_rotations + [path.rotations[-1]]))
    times = np.array(pseudo_times + [knot_times[-1]])
    v_max, a_max, _ = pseudo.progress_limits(settings)
    segments = len(pseudo.steps)
    staircase = (np.arange(segments + 1)[:, None] > np.arange(segments)[None]).astype(float)
    stretch = 1.0
    for _ in range(_MAX_STRETCHES):
        try:
            law = plan(staircase, times * stretch, method="lspb", max_velocity=v_max,
                       max_acceleration=a_max, on_limit=settings.on_limit)
        except TrajectoryError as error:
            j = error.joint or 0
            rejected = _limit_rejection(error, pseudo, j, (times[j + 1] - times[j]) * stretch,
                                        settings, arm)
            raise GoalRejected(rejected.reason, f"pass_through, pseudo via {rejected.detail}"
                               ) from None
        stretch *= law.time_scale
        # The blends at the pseudo via poses of via k (knots 2k-1 and 2k, segments 2k-2..2k) must
        # each fit in 2 d_k, so that pose k lies on the straight part at t_k. They shrink as
        # 1/stretch while d_k grows with it: sqrt of the ratio is the stretch still needed.
        b = blends(staircase, np.repeat(np.diff(times)[:, None] * stretch, segments, axis=1),
                   a_max)
        ratios = np.zeros(len(delta))
        for k in range(1, len(durations)):
            rows, columns = [2 * k - 1] * 2 + [2 * k] * 2, [2 * k - 2, 2 * k - 1, 2 * k - 1, 2 * k]
            finite = np.isfinite(a_max[columns])
            ratios[k - 1] = np.max(b.blend_times[rows, columns][finite], initial=0.0) / (
                2 * delta[k - 1] * stretch)
        if ratios.max() <= 1 + _LIMIT_TOLERANCE:
            break
        if settings.on_limit == "reject":
            k = int(np.argmax(ratios)) + 1
            pose = _pose_text(arm, path.positions[k], path.rotations[k])
            raise GoalRejected(
                "infeasible_blend", f"pass_through: via pose {k} at t = "
                f"{knot_times[k] * stretch:.4f} s ({pose}): the blends around its pseudo via "
                f"poses need {ratios.max():.4g}x the time to leave it on a straight part "
                f"(on_limit='reject')")
        stretch *= np.sqrt(ratios.max()) * (1 + _LIMIT_TOLERANCE)
    return pseudo, _TimeLaw(segments, [(0.0, law, slice(None))], knot_times * stretch, stretch,
                            "lspb")


# --- samples, IK and checks ----------------------------------------------------------------------

def _sample_times(duration, knot_times, period):
    """The setpoint grid k * period up to `duration`, plus the knot times; grid points closer than
    period / 2 to a knot give way to it (no tiny steps for the finite differences)."""
    grid = np.arange(int(np.floor(duration / period + 1e-9)) + 1) * period
    nearest = np.clip(np.searchsorted(knot_times, grid), 1, len(knot_times) - 1)
    gap = np.minimum(np.abs(grid - knot_times[nearest - 1]), np.abs(grid - knot_times[nearest]))
    times = np.union1d(grid[gap >= period / 2], knot_times)
    return times, np.searchsorted(times, knot_times)


def _solve(arm, path, law, start, limits, settings, sample_period):
    """Solve the samples, check them, stretch for the joint limits if allowed; the trajectory."""
    if len(start) < 6:
        raise GoalRejected("singularity", f"{len(start)} driven joints cannot follow a 6-D pose "
                                          f"(the 6 x {len(start)} Jacobian is singular everywhere)")
    stretch = 1.0
    for attempt in range(_MAX_STRETCHES):
        _check_duration(law.duration * stretch, law.time_scale * stretch, settings)
        times, knot_index = _sample_times(law.duration * stretch, law.knot_times * stretch,
                                          sample_period)
        progress = law.progress(times / stretch)
        target_positions, target_rotations, increments = path.at(progress)
        solutions, errors, tip_rotations, sigma = _solve_samples(
            arm, target_positions, target_rotations, increments, start, limits, settings, times)
        velocities, accelerations = _finite_differences(times, solutions, progress.resting)
        # (kind, estimates (n, J), the sample of each row's first, power of 1/k, limit, unit)
        checks = [("velocity", velocities, 0, 1, limits.velocity, "rad/s")]
        if law.method != "linear":  # (whose velocity jumps by design, as for joint goals)
            checks.append(("acceleration", accelerations, 1, 2, limits.acceleration, "rad/s^2"))
        if law.method == "jerk_limited" and limits.jerk is not None:
            checks += [("jerk", jerks, offset, 3, limits.jerk, "rad/s^3")
                       for jerks, offset in _jerks(times, solutions, velocities)]
        # a stretch of time by k divides each estimate by k^power
        ratios = [np.max(np.abs(values) / limit, initial=0.0) ** (1 / power)
                  for _, values, _, power, limit, _ in checks]
        ratio = max(ratios)
        if ratio <= 1 + _LIMIT_TOLERANCE:
            base_targets = arm.to_base(target_positions, target_rotations)
            tips = arm.to_base(target_positions - errors[:, :3], tip_rotations)
            return CartesianTrajectory(law.method, times, solutions, velocities, knot_index,
                                       law.time_scale * stretch, base_targets, tips, sigma)
        if settings.on_limit == "reject" or attempt == _MAX_STRETCHES - 1:
            # (stretching changes the samples, so IK residuals need not shrink with it: after
            # _MAX_STRETCHES the limits are reported as not met)
            kind, values, offset, _, limit, unit = next(
                check for check, r in zip(checks, ratios) if r > 1 + _LIMIT_TOLERANCE)
            i, j = np.unravel_index(np.argmax(np.abs(values) / limit), values.shape)
            k = i + offset
            how = "on_limit='reject'" if settings.on_limit == "reject" else \
                f"still, after stretching time {stretch:.4g}x in {_MAX_STRETCHES} tries"
            raise GoalRejected(f"{kind}_limit", f"at t = {times[k]:.4f} s ("
                               f"{_pose_text(arm, target_positions[k], target_rotations[k])}): "
                               f"joint {arm.joint_names[j]} needs {abs(values[i, j]):.4g} {unit},"
                               f" over max_{kind} {limit[j]:.4g} {unit} ({how})")
        stretch *= ratio * (1 + _STRETCH_MARGIN)


def _finite_differences(times, positions, resting):
    """Velocities (K, J) at the samples: v_k = (h_k-1 d_k + h_k d_k-1) / (h_k-1 + h_k), d_k the
    slope of step k (exact for parabolas); at the ends the slope; 0 where the time law rests
    (`resting` (K,), e.g. at a via pose, where the two segments' slopes differ).
    Accelerations (K-2, J): a_k = 2 (d_k - d_k-1) / (h_k-1 + h_k)."""
    h = np.diff(times)[:, None]
    slopes = np.diff(positions, axis=0) / h
    velocities = np.empty_like(positions)
    velocities[1:-1] = (h[:-1] * slopes[1:] + h[1:] * slopes[:-1]) / (h[:-1] + h[1:])
    velocities[0], velocities[-1] = slopes[0], slopes[-1]
    velocities[resting] = 0.0
    accelerations = 2.0 * np.diff(slopes, axis=0) / (h[:-1] + h[1:])
    return velocities, accelerations


def _jerks(times, positions, velocities):
    """The jerk estimates the stream's check makes of these samples (`check`), each with the
    index of the sample its rows start at: third divided differences of the positions, 6
    q[t_k-1..t_k+2] (K-3, J), and second divided differences of the velocities, 2 v[t_k-1..t_k+1]
    (K-2, J); both are means of the jerk over their spans (exact for cubics)."""
    def divided(values, order):
        for n in range(1, order + 1):
            values = np.diff(values, axis=0) / (times[n:] - times[:-n])[:, None]
        return values

    return [(6.0 * divided(positions, 3), 1), (2.0 * divided(velocities, 2), 1)]


def _solve_samples(arm, target_positions, target_rotations, increments, start, limits, settings,
                   times):
    """Damped least squares at every sample, warm-started (module docstring); raises GoalRejected
    for the first sample that is unreachable, singular or a joint jump away from the previous."""
    count, n = len(target_positions), len(start)
    solutions = np.empty((count, n))
    errors = np.empty((count, 6))
    tip_rotations = np.empty((count, 3, 3))
    stacked_minimum = np.empty(count)  # sqrt(sigma_min^2 + lambda^2), the stacked matrix's 6th
    model, data, tip, q_index = arm.model, arm.data, arm.tip_id, arm.q_index
    columns, continuous = arm.v_columns, arm.continuous.any()
    lower, upper = limits.lower, limits.upper
    jacobian, log3, frame = pinocchio.computeFrameJacobian, pinocchio.log3, \
        pinocchio.LOCAL_WORLD_ALIGNED
    minimum, maximum, subtract = np.minimum, np.maximum, np.subtract
    # [J; lambda I] dq = [e; 0] in the least-squares sense is the damped least-squares step.
    stacked = np.zeros((6 + n, n))
    stacked[6:] = DAMPING * np.eye(n)
    jacobian_rows = stacked[:6]
    svd = eigenpy.ColPivHhJacobiSVD(6 + n, n, _SVD_OPTIONS)
    right_side = np.zeros(6 + n)
    error = right_side[:6]
    position_error, orientation_error = right_side[:3], right_side[3:6]
    position_tolerance2 = settings.ik_position_tolerance ** 2
    orientation_tolerance2 = settings.ik_orientation_tolerance ** 2
    threshold = settings.singularity_threshold
    singular2 = threshold * threshold + DAMPING * DAMPING
    q = arm.q
    x = start.copy()
    failure = None
    for k in range(count):
        if k:  # warm start: one step with the previous factorization toward this target
            error += increments[k - 1]
            x += svd.solve(right_side)
            minimum(x, upper, out=x)
            maximum(x, lower, out=x)
        target_position, target_rotation = target_positions[k], target_rotations[k]
        for _ in range(MAX_IK_ITERATIONS):
            if continuous:
                arm.set(x)
            else:
                q[q_index] = x
            jacobian_rows[:] = jacobian(model, data, q, tip, frame)[:, columns]
            svd.compute(stacked, _SVD_OPTIONS)
            placement = data.oMf[tip]
            rotation = placement.rotation
            subtract(target_position, placement.translation, out=position_error)
            orientation_error[:] = log3(target_rotation @ rotation.T)
            if position_error @ position_error <= position_tolerance2 and \
                    orientation_error @ orientation_error <= orientation_tolerance2:
                break
            x += svd.solve(right_side)
            minimum(x, upper, out=x)
            maximum(x, lower, out=x)
        else:
            failure = ("unreachable", k)
            break
        weakest = svd.singularValues()[5]
        solutions[k], errors[k], tip_rotations[k], stacked_minimum[k] = x, error, rotation, weakest
        if weakest * weakest < singular2:
            failure = ("singularity", k)
            break
    sigma = np.sqrt(np.maximum(stacked_minimum ** 2 - DAMPING * DAMPING, 0.0))
    # The first failing sample gives the reason; at one sample unreachable and singularity come
    # before a jump, so jumps count up to the sample before a failure.
    valid = count if failure is None else failure[1]
    steps = np.abs(np.diff(solutions[:valid], axis=0))
    jumps = np.flatnonzero(steps.max(axis=1, initial=0.0) > settings.max_joint_step)
    if len(jumps):
        k = int(jumps[0]) + 1
        j = int(np.argmax(steps[k - 1]))
        raise GoalRejected(
            "joint_jump", f"between t = {times[k - 1]:.4f} and {times[k]:.4f} s ("
            f"{_pose_text(arm, target_positions[k], target_rotations[k])}): joint "
            f"{arm.joint_names[j]} moves {steps[k - 1, j]:.4g} rad, more than max_joint_step "
            f"{settings.max_joint_step:g} rad (a sudden change in the joint angles)")
    if failure is not None:
        reason, k = failure
        pose = _pose_text(arm, target_positions[k], target_rotations[k])
        if reason == "unreachable":
            at_limit = [arm.joint_names[j] for j in np.flatnonzero((x <= lower) | (x >= upper))]
            raise GoalRejected(
                "unreachable", f"at t = {times[k]:.4f} s the IK did not reach {pose} in "
                f"{MAX_IK_ITERATIONS} iterations: position error "
                f"{np.linalg.norm(position_error):.3g} m (ik_position_tolerance "
                f"{settings.ik_position_tolerance:g}), orientation error "
                f"{np.linalg.norm(orientation_error):.3g} rad (ik_orientation_tolerance "
                f"{settings.ik_orientation_tolerance:g})"
                + (f"; joints at their limits: {', '.join(at_limit)}" if at_limit else ""))
        raise GoalRejected(
            "singularity", f"at t = {times[k]:.4f} s ({pose}) the smallest singular value of the "
            f"tip Jacobian is {sigma[k]:.4g}, below singularity_threshold {threshold:g}")
    return solutions, errors, tip_rotations, sigma


def plan_cartesian_motion(robot, joint_index, motion, start, poses, times, frame, base_frame,
                          limits, settings, sample_period):
    """The Motion that carries out a Cartesian goal from time `start` (seconds): a straight line
    cannot start from a moving arm without a velocity jump, so if the state of `motion` at
    `start` moves, every joint first brakes to rest (`motion.brake`: at max_acceleration; with
    jerk_limited and limits.jerk, time-optimally under max_acceleration and max_jerk from the
    state's acceleration, which stays continuous), and the line starts where they stopped.
    joint_index: the node's joints as indices into robot.joint_names; poses: (xyz m,
    quaternion xyzw) in base_frame; settings: `cartesian.CartesianSettings`, whose
    max_duration bounds the line and the brake together. Raises GoalRejected."""
    q0, v0, a0 = motion.sample(start)
    joints = np.arange(len(q0))
    parts, line_start, q_line = [], start, q0
    jerk_limited = settings.interpolator == "jerk_limited" and limits.jerk is not None
    if np.any(v0 != 0) or (jerk_limited and np.any(a0 != 0)):
        stopping = brake(q0, v0, a0, limits, joints, jerk_limited)
        parts.append(Part(start, joints, stopping))
        line_start, q_line = start + stopping.duration, stopping.knot_positions[-1]
    line = plan_cartesian_goal(robot, joint_index, q_line, poses, times, frame, base_frame,
                               limits, settings, sample_period)
    parts.append(Part(line_start, joints, line))
    result = Motion(q0, tuple(parts))
    check_motion_duration(result, start, line.time_scale, settings.max_duration)
    return result
