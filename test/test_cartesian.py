"""trajectory_server.cartesian: straight lines in the operational space solved by IK at every
sample, and the rejections (unreachable, singularity, joint jump, limits, bad input). No ROS.

Forward kinematics is recomputed here with pinocchio from the returned joint samples, so the
checks do not rely on the planner's own bookkeeping."""

import math

import numpy as np
import pinocchio
import pytest

from trajectory_server.cartesian import CartesianSettings, plan_cartesian_goal, tip_pose
from trajectory_server.errors import GoalRejected
from trajectory_server.limits import Limits
from trajectory_server.robot import load_robot, robot_urdf_directory

PERIOD = 0.01  # s, the node's default 100 Hz
TURN = math.radians(30)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def rotation(quaternion_xyzw):
    x, y, z, w = quaternion_xyzw
    return pinocchio.Quaternion(w, x, y, z).toRotationMatrix()


def quaternion(rotation_matrix):
    return pinocchio.Quaternion(rotation_matrix).coeffs().copy()


def forward_kinematics(robot, positions, frame=None):
    """World tip positions (K, 3) and rotations (K, 3, 3) of arm positions (K, J)."""
    model = robot.model
    data = model.createData()
    frame_id = model.getFrameId(frame or robot.tip_frame)
    p, r = [], []
    for x in positions:
        pinocchio.framesForwardKinematics(model, data, robot.configuration(x))
        p.append(data.oMf[frame_id].translation.copy())
        r.append(data.oMf[frame_id].rotation.copy())
    return np.array(p), np.array(r)


def angle_between(a, b):
    return np.linalg.norm(pinocchio.log3(a.T @ b))


def line_goal(robot, start=None, step=(0.2, 0.0, 0.0), turn=0.0, axis=(0.0, 0.0, 1.0)):
    """The start tip pose and a goal `step` metres away, turned by `turn` rad about the tool
    `axis`: (p0, R0, goal pose)."""
    p0, q0 = tip_pose(robot, robot.home if start is None else start)
    r0 = rotation(q0)
    r1 = r0 @ pinocchio.exp3(turn * np.asarray(axis))
    return p0, r0, (p0 + np.asarray(step), quaternion(r1))


def finite_differences(times, positions):
    h = np.diff(times)[:, None]
    slopes = np.diff(positions, axis=0) / h
    return slopes, 2 * np.diff(slopes, axis=0) / (h[:-1] + h[1:])


def rejection(*args, **kwargs):
    with pytest.raises(GoalRejected) as caught:
        plan_cartesian_goal(*args, **kwargs)
    return caught.value


# --- the straight line -------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["lspb", "quintic"])
@pytest.mark.parametrize("turn", [0.0, TURN])
def test_every_sample_lies_on_the_line_with_the_matching_orientation(panda, method, turn):
    p0, r0, goal = line_goal(panda, turn=turn)
    settings = CartesianSettings(interpolator=method)
    trajectory = plan_cartesian_goal(panda, None, panda.home, [goal], None,
                                     settings=settings, sample_period=PERIOD)
    tips, tip_rotations = forward_kinematics(panda, trajectory.positions)
    direction = np.array([1.0, 0.0, 0.0])
    along = (tips - p0) @ direction
    off_line = np.linalg.norm(tips - p0 - along[:, None] * direction, axis=1)
    assert off_line.max() < 1e-4
    assert along.min() > -1e-4 and along.max() < 0.2 + 1e-4
    # One s for both: the orientation belongs to the point reached on the line.
    s = along / 0.2
    turn_vector = pinocchio.log3(r0.T @ rotation(goal[1]))
    errors = [angle_between(r0 @ pinocchio.exp3(si * turn_vector), r) for si, r in
              zip(s, tip_rotations)]
    assert max(errors) < 1e-3
    np.testing.assert_allclose(tips[-1], goal[0], atol=1e-4)
    assert angle_between(tip_rotations[-1], rotation(goal[1])) < 1e-3


def test_lspb_tip_speed_accelerates_cruises_at_the_limit_and_decelerates(panda):
    _, _, goal = line_goal(panda, turn=TURN)
    v, a = 0.1, 0.5  # m/s, m/s^2: v^2/a = 2 cm, so 20 cm has a long cruise
    settings = CartesianSettings(interpolator="lspb", max_linear_velocity=v,
                                 max_linear_acceleration=a)
    trajectory = plan_cartesian_goal(panda, None, panda.home, [goal], None, settings=settings,
                                     sample_period=PERIOD)
    assert trajectory.duration == pytest.approx(0.2 / v + v / a)  # translation is the slower
    tips, _ = forward_kinematics(panda, trajectory.positions)
    times = trajectory.times
    speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / np.diff(times)
    middle = 0.5 * (times[1:] + times[:-1])
    blend = v / a
    cruise = (middle > blend + PERIOD) & (middle < trajectory.duration - blend - PERIOD)
    np.testing.assert_allclose(speed[cruise], v, rtol=1e-3)  # the flat top at the limit
    rising, falling = middle < blend, middle > trajectory.duration - blend
    np.testing.assert_allclose(speed[rising], a * middle[rising], atol=2e-4)
    np.testing.assert_allclose(speed[falling], a * (trajectory.duration - middle[falling]),
                               atol=2e-4)
    assert speed.max() < v * (1 + 1e-3)


def test_the_rotation_can_be_the_slower_part(panda):
    _, _, goal = line_goal(panda, step=(0.01, 0, 0), turn=TURN)
    settings = CartesianSettings(interpolator="lspb", max_angular_velocity=0.5,
                                 max_angular_acceleration=1.0)
    trajectory = plan_cartesian_goal(panda, None, panda.home, [goal], None, settings=settings,
                                     sample_period=PERIOD)
    assert trajectory.duration == pytest.approx(TURN / 0.5 + 0.5 / 1.0)


def test_joint_limits_hold_on_the_samples_after_stretching(panda):
    _, _, goal = line_goal(panda, turn=TURN)
    limits = Limits(panda.lower, panda.upper, 0.05 * panda.max_velocity,
                    0.05 * panda.max_acceleration)
    trajectory = plan_cartesian_goal(panda, None, panda.home, [goal], [2.0], limits=limits,
                                     sample_period=PERIOD)
    assert trajectory.time_scale > 1
    assert trajectory.duration == pytest.approx(2.0 * trajectory.time_scale)
    slopes, accelerations = finite_differences(trajectory.times, trajectory.positions)
    assert np.all(np.abs(trajectory.velocities) <= limits.velocity * (1 + 1e-9))
    assert np.all(np.abs(accelerations) <= limits.acceleration * (1 + 1e-9))
    assert np.all(np.abs(slopes) <= limits.velocity * 1.01)
    assert np.all((trajectory.positions >= panda.lower) & (trajectory.positions <= panda.upper))
    # The default limits leave the same goal at its given time.
    fits = plan_cartesian_goal(panda, None, panda.home, [goal], [2.0], sample_period=PERIOD)
    assert fits.time_scale == 1 and fits.duration == pytest.approx(2.0)


@pytest.mark.parametrize("scale, reason", [((0.05, 1.0), "velocity_limit"),
                                           ((1.0, 0.01), "acceleration_limit")])
def test_joint_limits_reject_when_asked(panda, scale, reason):
    _, _, goal = line_goal(panda)
    limits = Limits(panda.lower, panda.upper, scale[0] * panda.max_velocity,
                    scale[1] * panda.max_acceleration)
    error = rejection(panda, None, panda.home, [goal], [2.0], limits=limits,
                      settings=CartesianSettings(on_limit="reject"), sample_period=PERIOD)
    assert error.reason == reason
    assert "t = " in error.detail and "p = (" in error.detail and "panda_joint" in error.detail


def test_given_times_too_short_for_the_cartesian_limits_stretch_or_reject(panda):
    _, _, goal = line_goal(panda)
    settings = CartesianSettings(interpolator="lspb", max_linear_velocity=0.25)
    stretched = plan_cartesian_goal(panda, None, panda.home, [goal], [0.5], settings=settings,
                                    sample_period=PERIOD)
    assert stretched.time_scale > 1 and stretched.duration > 0.8  # 0.2 m at 0.25 m/s at least
    error = rejection(panda, None, panda.home, [goal], [0.5],
                      settings=CartesianSettings(interpolator="quintic", on_limit="reject"),
                      sample_period=PERIOD)
    assert error.reason == "velocity_limit" and "max_linear_velocity" in error.detail


def test_the_result_streams_like_a_joint_trajectory(panda):
    _, _, goal = line_goal(panda, turn=TURN)
    trajectory = plan_cartesian_goal(panda, None, panda.home, [goal], [2.0], sample_period=PERIOD)
    q, qd, _ = trajectory.sample(trajectory.times)
    np.testing.assert_array_equal(q, trajectory.positions)  # the IK solutions exactly
    np.testing.assert_array_equal(qd[:-1], trajectory.velocities[:-1])
    # At the end time, the Hermite cubic's end value (the plan's end state), 0 up to rounding.
    np.testing.assert_allclose(qd[-1], trajectory.velocities[-1], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(trajectory.positions[0], panda.home)
    np.testing.assert_array_equal(trajectory.velocities[[0, -1]], 0.0)
    assert trajectory.duration == pytest.approx(2.0) and trajectory.time_scale == 1.0
    assert trajectory.knot_times.shape == (2, 7) and trajectory.knot_positions.shape == (2, 7)
    np.testing.assert_array_equal(trajectory.knot_positions[-1], trajectory.positions[-1])
    # Velocities consistent with the positions: the mean velocity over each step.
    h = np.diff(trajectory.times)[:, None]
    np.testing.assert_allclose(np.diff(trajectory.positions, axis=0) / h,
                               0.5 * (trajectory.velocities[1:] + trajectory.velocities[:-1]),
                               atol=2e-3)
    after, _, _ = trajectory.sample([trajectory.duration + 1.0])
    np.testing.assert_array_equal(after[0], trajectory.positions[-1])
    # The exposed tip poses are the forward kinematics of the samples.
    tips, tip_rotations = forward_kinematics(panda, trajectory.positions)
    np.testing.assert_allclose(trajectory.tip_positions, tips, atol=1e-12)
    np.testing.assert_allclose(trajectory.tip_rotations, tip_rotations, atol=1e-12)
    assert np.all(trajectory.smallest_singular_values >= 0.01)


def test_the_screw_motion_of_se3_interpolation_leaves_the_line_ours_does_not(panda):
    p0, r0, goal = line_goal(panda, turn=TURN)
    start, end = pinocchio.SE3(r0, p0), pinocchio.SE3(rotation(goal[1]), goal[0])
    direction = np.array([1.0, 0.0, 0.0])

    def off_line(points):
        relative = points - p0
        return np.linalg.norm(relative - np.outer(relative @ direction, direction), axis=1).max()

    screw = np.array([pinocchio.SE3.Interpolate(start, end, s).translation
                      for s in np.linspace(0, 1, 101)])
    assert off_line(screw) > 5e-3  # 13 mm for this 20 cm, 30 degree move
    trajectory = plan_cartesian_goal(panda, None, panda.home, [goal], None, sample_period=PERIOD)
    assert off_line(forward_kinematics(panda, trajectory.positions)[0]) < 1e-4


# --- via poses -----------------------------------------------------------------------------------

def via_goal(panda):
    p0, r0, _ = line_goal(panda)
    via = (p0 + [0.1, 0.0, 0.0], quaternion(r0 @ pinocchio.exp3(np.array([0.0, 0.0, 0.3]))))
    end = (p0 + [0.1, 0.1, -0.05], quaternion(r0))
    return via, end


@pytest.mark.parametrize("times", [None, [1.0, 2.0]])
def test_pass_through_reaches_every_via_pose_exactly_without_stopping(panda, times):
    via, end = via_goal(panda)
    settings = CartesianSettings(interpolator="lspb", pass_through=True)
    trajectory = plan_cartesian_goal(panda, None, panda.home, [via, end], times,
                                     settings=settings, sample_period=PERIOD)
    via_time = trajectory.knot_times[1, 0]
    if times is not None:
        assert via_time == pytest.approx(1.0) and trajectory.duration == pytest.approx(2.0)
    k = int(np.flatnonzero(trajectory.times == via_time)[0])
    np.testing.assert_allclose(trajectory.target_positions[k], via[0], atol=1e-12)
    assert angle_between(trajectory.target_rotations[k], rotation(via[1])) < 1e-12
    tips, tip_rotations = forward_kinematics(panda, trajectory.positions)
    np.testing.assert_allclose(tips[k], via[0], atol=1e-4)
    assert angle_between(tip_rotations[k], rotation(via[1])) < 1e-3
    np.testing.assert_allclose(tips[-1], end[0], atol=1e-4)
    tip_speed = np.linalg.norm(tips[k + 1] - tips[k - 1]) / (trajectory.times[k + 1]
                                                              - trajectory.times[k - 1])
    assert tip_speed > 0.05  # m/s: passing, not stopping
    assert np.all(np.abs(trajectory.velocities) <= panda.max_velocity)


def test_without_pass_through_the_arm_stops_at_the_via_pose(panda):
    via, end = via_goal(panda)
    trajectory = plan_cartesian_goal(panda, None, panda.home, [via, end], [1.0, 2.0],
                                     settings=CartesianSettings(interpolator="lspb"),
                                     sample_period=PERIOD)
    k = int(np.flatnonzero(trajectory.times == 1.0)[0])
    np.testing.assert_array_equal(trajectory.velocities[k], 0.0)
    tips, _ = forward_kinematics(panda, trajectory.positions[k - 1:k + 2])
    np.testing.assert_allclose(tips[1], via[0], atol=1e-4)
    # Both segments are straight: the points before the via lie on the first line.
    first = forward_kinematics(panda, trajectory.positions[trajectory.times <= 1.0])[0]
    start = first[0]
    assert np.abs(first[:, 1:] - start[1:]).max() < 1e-4


# --- rejections ----------------------------------------------------------------------------------

def test_a_pose_two_metres_away_is_unreachable_whatever_the_timing(panda):
    """Beyond the arm's reach (its links laid end to end from joint 1): refused up front, with
    the same answer timed from the limits or in 4 s."""
    _, _, goal = line_goal(panda, step=(2.0, 0.0, 0.0))
    errors = [rejection(panda, None, panda.home, [goal], times, sample_period=PERIOD)
              for times in (None, [4.0])]
    assert [e.reason for e in errors] == ["unreachable"] * 2
    assert errors[0].detail == errors[1].detail
    assert "poses[0] (p = (" in errors[0].detail and "panda_joint1" in errors[0].detail


def test_a_pose_within_reach_that_the_ik_cannot_reach(panda):
    """0.6 m on: inside the bound of the reach, outside the workspace; the IK finds out where
    along the line (the target leaves the workspace, or the stretching arm reaches a singularity
    first)."""
    _, _, goal = line_goal(panda, step=(0.6, 0.0, 0.0))
    error = rejection(panda, None, panda.home, [goal], None, sample_period=PERIOD)
    assert error.reason in ("unreachable", "singularity")
    assert "t = " in error.detail and "p = (" in error.detail


def test_a_path_through_the_ur5_wrist_singularity_is_rejected(ur5):
    start, end = ur5.home.copy(), ur5.home.copy()
    start[4], end[4] = -0.3, 0.3  # wrist 2 through 0: wrist 1 and 3 axes align on the way
    goal = tip_pose(ur5, end)
    error = rejection(ur5, None, start, [goal], None, sample_period=PERIOD)
    assert error.reason == "singularity"
    assert "smallest singular value" in error.detail and "t = " in error.detail


def test_a_joint_jump_is_caught_by_max_joint_step_whatever_on_limit_says(panda):
    _, _, goal = line_goal(panda, turn=TURN)
    plan_cartesian_goal(panda, None, panda.home, [goal], [2.0], sample_period=PERIOD)  # fine
    for on_limit in ("scale", "reject"):
        settings = CartesianSettings(max_joint_step=1e-4, on_limit=on_limit)
        error = rejection(panda, None, panda.home, [goal], [2.0], settings=settings,
                          sample_period=PERIOD)
        assert error.reason == "joint_jump"
        assert "max_joint_step" in error.detail and "between t = " in error.detail


def test_frames_must_exist_and_the_base_must_be_fixed(panda):
    _, _, goal = line_goal(panda)
    assert rejection(panda, None, panda.home, [goal], None, frame="no_such_frame",
                     sample_period=PERIOD).reason == "unknown_frame"
    assert rejection(panda, None, panda.home, [goal], None, base_frame="no_such_frame",
                     sample_period=PERIOD).reason == "unknown_frame"
    error = rejection(panda, None, panda.home, [goal], None, base_frame="panda_link3",
                      sample_period=PERIOD)
    assert error.reason == "frame_not_fixed" and "panda_joint3" in error.detail


@pytest.mark.parametrize("pose, reason", [
    (((0.4, float("nan"), 0.5), (1.0, 0.0, 0.0, 0.0)), "not_finite"),
    (((0.4, 0.0, 0.5), (1.0, 0.0, float("nan"), 0.0)), "not_finite"),
    (((0.4, 0.0, 0.5), (1.0, 0.0, 0.0, 0.01)), "quaternion_not_unit"),
    (((0.4, 0.0, 0.5), (1.0, 0.0, 0.0)), "invalid_input"),
])
def test_bad_poses_are_rejected(panda, pose, reason):
    error = rejection(panda, None, panda.home, [pose], None, sample_period=PERIOD)
    assert error.reason == reason and "poses[0]" in error.detail


def test_a_quaternion_within_1e_6_of_unit_is_accepted(panda):
    _, _, (position, q) = line_goal(panda, step=(0.02, 0, 0))
    plan_cartesian_goal(panda, None, panda.home, [(position, q * (1 + 5e-7))], None,
                        sample_period=PERIOD)


def test_a_first_pose_at_time_zero_must_be_the_current_tip_pose(panda):
    p0, r0, goal = line_goal(panda, step=(0.05, 0, 0))
    q0 = quaternion(r0)
    away = (p0 + [0.001, 0, 0], q0)
    error = rejection(panda, None, panda.home, [away, goal], [0.0, 1.0], sample_period=PERIOD)
    assert error.reason == "start_mismatch" and "p = (" in error.detail
    turned = (p0, quaternion(r0 @ pinocchio.exp3(np.array([0.0, 0.0, 0.01]))))
    assert rejection(panda, None, panda.home, [turned, goal], [0.0, 1.0],
                     sample_period=PERIOD).reason == "start_mismatch"
    for same in ((p0, q0), (p0, -q0)):  # q and -q are the same rotation
        trajectory = plan_cartesian_goal(panda, None, panda.home, [same, goal], [0.0, 1.0],
                                         sample_period=PERIOD)
        assert trajectory.duration == pytest.approx(1.0)


def test_bad_times_are_rejected(panda):
    _, _, goal = line_goal(panda)
    cases = [([-1.0], "negative_time"), ([float("nan")], "not_finite"),
             ([1.0, 1.0], "time_not_increasing"), ([0.0, 0.0, 1.0], "time_not_increasing")]
    for times, reason in cases:
        poses = [goal] * len(times)
        assert rejection(panda, None, panda.home, poses, times,
                         sample_period=PERIOD).reason == reason
    assert rejection(panda, None, panda.home, [], None, sample_period=PERIOD).reason == \
        "no_points"


# --- robots and frames ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["ur5", "xarm7", "kinova", "urdf path"])  # kinova: continuous
def test_other_robots_follow_a_short_line(name):
    if name == "urdf path":
        robot = load_robot(str(robot_urdf_directory() / "ur_description/urdf/ur5_robot.urdf"))
        start = load_robot("ur5").home
    else:
        robot = load_robot(name)
        start = robot.home
    p0, _, goal = line_goal(robot, start=start, step=(0.0, 0.05, -0.03), turn=0.2,
                            axis=(1.0, 0.0, 0.0))
    trajectory = plan_cartesian_goal(robot, None, start, [goal], None, sample_period=PERIOD)
    tips, tip_rotations = forward_kinematics(robot, trajectory.positions)
    direction = np.array([0.0, 0.05, -0.03]) / np.linalg.norm([0.0, 0.05, -0.03])
    relative = tips - p0
    assert np.linalg.norm(relative - np.outer(relative @ direction, direction), axis=1).max() \
        < 1e-4
    np.testing.assert_allclose(tips[-1], goal[0], atol=1e-4)
    assert angle_between(tip_rotations[-1], rotation(goal[1])) < 1e-3


def test_poses_in_a_fixed_base_frame_and_a_reordered_joint_subset(ur5):
    # The UR "base" frame is turned by pi about z from base_link: +x there is -x in the world.
    p_base, q_base = tip_pose(ur5, ur5.home, base_frame="base")
    p_world, _ = tip_pose(ur5, ur5.home)
    np.testing.assert_allclose(p_base[:2], -p_world[:2], atol=1e-12)
    goal = (p_base + [0.05, 0.0, 0.0], q_base)
    order = np.arange(6)[::-1]
    trajectory = plan_cartesian_goal(ur5, order, ur5.home[order], [goal], None,
                                     base_frame="base", sample_period=PERIOD)
    tips, _ = forward_kinematics(ur5, trajectory.positions[:, np.argsort(order)])
    np.testing.assert_allclose(tips[-1], p_world + [-0.05, 0.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(trajectory.tip_positions[-1], goal[0], atol=1e-4)
