"""Cartesian goals with interpolator jerk_limited: the tip within max_linear_jerk and
max_angular_jerk, each segment time-optimal as Ruckig (called here directly) computes it, the
joints within max_jerk (stretched, or rejected jerk_limit, where that binds), given times, the
brakes before a line and on a cancel, and total errors. No ROS.

The tip is measured from the commanded path at the samples (`target_positions`,
`target_rotations`) and the joints from their samples, by divided differences: each is a mean
of the derivative over its span, so it cannot pass a limit the motion keeps (1 % allowed)."""

import math

import numpy as np
import pinocchio
import pytest
import ruckig
from test_cartesian import line_goal, quaternion

from trajectory_server.cartesian import (CartesianSettings, plan_cartesian_goal,
                                         plan_cartesian_motion, tip_pose)
from trajectory_server.errors import REASONS, GoalRejected
from trajectory_server.interpolation import MIN_SEGMENT_DURATION, plan
from trajectory_server.jerk import rest_to_rest_duration
from trajectory_server.limits import Limits
from trajectory_server.motion import Motion, Part, brake_motion
from trajectory_server.parameters import TABLE, refusal, robot_context
from trajectory_server.robot import load_robot

PANDA = load_robot("panda")
PERIOD = 0.001  # s: 1 kHz, where an acceleration step shows as a jerk of step / 1 ms
JERK_LIMITED = CartesianSettings(interpolator="jerk_limited")
FD = 1.01  # the 1 % finite differences are allowed
TURN = math.radians(30)


def limits(max_jerk=PANDA.max_jerk):
    return Limits(PANDA.lower, PANDA.upper, PANDA.max_velocity, PANDA.max_acceleration,
                  np.broadcast_to(np.asarray(max_jerk, dtype=float), (7,)).copy())


def divided(times, values, order):
    """order! times the order-th divided differences of values (K, ...) over times (K,): the
    mean of the order-th derivative over each span of order + 1 samples."""
    values = np.asarray(values, dtype=float)
    for n in range(1, order + 1):
        span = (times[n:] - times[:-n]).reshape((-1,) + (1,) * (values.ndim - 1))
        values = n * np.diff(values, axis=0) / span
    return values


def peak_norm(values):
    return float(np.max(np.linalg.norm(values.reshape(len(values), -1), axis=1), initial=0.0))


def turned(rotations):
    """The angle turned along the samples (K,) rad, summed sample to sample (each rotation
    step is about one axis per segment, so this is theta_i s_i(t) plus the segments before)."""
    steps = [np.linalg.norm(pinocchio.log3(a.T @ b)) for a, b in zip(rotations[:-1],
                                                                      rotations[1:])]
    return np.concatenate([[0.0], np.cumsum(steps)])


def ruckig_duration(v, a, j):
    """Ruckig's own time-optimal duration of 0 -> 1 at rest under v, a, j (one joint)."""
    otg, inp, out = ruckig.Ruckig(1), ruckig.InputParameter(1), ruckig.Trajectory(1)
    inp.current_position, inp.target_position = [0.0], [1.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    assert otg.calculate(inp, out) == ruckig.Result.Working
    return out.duration


def progress_limits(length, angle, settings=JERK_LIMITED):
    """min(linear / L, angular / theta) for velocity, acceleration, jerk (the brief's rule)."""
    def bound(kind):
        linear = getattr(settings, f"max_linear_{kind}") / length if length else math.inf
        angular = getattr(settings, f"max_angular_{kind}") / angle if angle else math.inf
        return min(linear, angular)
    return bound("velocity"), bound("acceleration"), bound("jerk")


def assert_tip_within_limits(trajectory, settings=JERK_LIMITED):
    """Tip velocity, acceleration and jerk (linear and angular) from the commanded samples
    within the Cartesian limits; returns the peak linear and angular jerk."""
    t = trajectory.times
    p, angle = trajectory.target_positions, turned(trajectory.target_rotations)
    for order, kind in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
        linear = peak_norm(divided(t, p, order))
        angular = float(np.max(np.abs(divided(t, angle, order)), initial=0.0))
        assert linear <= getattr(settings, f"max_linear_{kind}") * FD, (kind, linear)
        assert angular <= getattr(settings, f"max_angular_{kind}") * FD, (kind, angular)
    return peak_norm(divided(t, p, 3)), float(np.abs(divided(t, angle, 3)).max())


def joint_jerk(times, positions, velocities):
    """The peak |jerk| per joint as `trajectory_server check` estimates it from a stream:
    third differences of positions and second differences of velocities."""
    return np.maximum(np.abs(divided(times, positions, 3)).max(axis=0),
                      np.abs(divided(times, velocities, 2)).max(axis=0))


def streamed(trajectory, start=0.0, before=0.01, after=0.01):
    """The stream of a trajectory (or Motion) at 1 kHz from `before` s before `start` to
    `after` s after its end, as the node sends it: times, positions, velocities."""
    end = trajectory.end if isinstance(trajectory, Motion) else trajectory.duration
    t = start + np.arange(-round(before / PERIOD), round((end - start + after) / PERIOD)) * PERIOD
    if isinstance(trajectory, Motion):
        q, v, _ = (np.array(x) for x in zip(*(trajectory.sample(x) for x in t)))
        return t, q, v
    q, v, _ = trajectory.sample(np.clip(t, 0.0, None))
    return t, q, v


def assert_continuous(t, q, v, max_jerk):
    """Positions and velocities step no more than the limits allow in a tick, and the
    accelerations (velocity differences) no more than max_jerk allows: p, v, a continuous."""
    h = np.diff(t)[:, None]
    assert np.all(np.abs(np.diff(q, axis=0)) <= PANDA.max_velocity * h * FD)
    assert np.all(np.abs(np.diff(v, axis=0)) <= PANDA.max_acceleration * h * FD)
    a = np.diff(v, axis=0) / h
    assert np.all(np.abs(np.diff(a, axis=0)) <= max_jerk * h[1:] * FD)


def rotated(p0, r0, step, turn, axis=(0.0, 0.0, 1.0)):
    return (p0 + np.asarray(step), quaternion(r0 @ pinocchio.exp3(turn * np.asarray(axis))))


# --- a line, time-optimal under the Cartesian limits -------------------------------------------

@pytest.mark.parametrize("step, turn", [((0.05, 0.0, 0.0), 0.0), ((0.2, 0.1, -0.1), 0.5),
                                        ((0.0, 0.0, 0.0), 0.8)])
def test_a_line_is_ruckig_time_optimal_and_keeps_the_tip_and_joint_limits(step, turn):
    """Translation only (the linear limits bind), both, and a turn in place (the angular ones)."""
    p0, r0, _ = line_goal(PANDA)
    goal = rotated(p0, r0, step, turn)
    trajectory = plan_cartesian_goal(PANDA, None, PANDA.home, [goal], settings=JERK_LIMITED,
                                     sample_period=PERIOD)
    reference = ruckig_duration(*progress_limits(np.linalg.norm(step), turn))
    assert trajectory.duration == pytest.approx(reference, rel=1e-9)
    assert trajectory.time_scale == 1.0 and trajectory.method == "jerk_limited"
    linear, angular = assert_tip_within_limits(trajectory)
    # The binding limit is reached (a 2 ms phase at max jerk shows as 2/3 of it or more in
    # third differences over 3 ms).
    binding = linear / 500.0 if np.linalg.norm(step) / 500.0 >= turn / 2000.0 else \
        angular / 2000.0
    assert binding > 0.6, (linear, angular)
    t, q, v = streamed(trajectory)
    peak = joint_jerk(t, q, v)
    assert np.all(peak <= PANDA.max_jerk * FD), peak
    assert_continuous(t, q, v, PANDA.max_jerk)
    np.testing.assert_allclose(tip_pose(PANDA, trajectory.positions[-1])[0], goal[0], atol=1e-4)


def test_a_short_line_that_reaches_neither_limit_lasts_the_closed_form():
    """1 cm at max_linear_jerk 5 m/s^3: T = 2 (4 d / j)^(1/3) = 0.4 s, peak acceleration
    j T / 4 = 0.5 m/s^2 and speed j T^2 / 16 = 0.05 m/s, under the limits 1 and 0.25."""
    settings = CartesianSettings(interpolator="jerk_limited", max_linear_jerk=5.0)
    p0, _, goal = line_goal(PANDA, step=(0.0, 0.01, 0.0))
    trajectory = plan_cartesian_goal(PANDA, None, PANDA.home, [goal], settings=settings,
                                     sample_period=PERIOD)
    assert trajectory.duration == pytest.approx(2 * (4 * 0.01 / 5.0) ** (1 / 3), rel=1e-9)
    linear, _ = assert_tip_within_limits(trajectory, settings)
    assert linear > 0.95 * 5.0
    acceleration = peak_norm(divided(trajectory.times, trajectory.target_positions, 2))
    assert acceleration == pytest.approx(0.5, rel=0.02)


def test_a_path_of_several_poses_stops_at_each_within_every_limit():
    """Four segments (a translation, a turn with a translation, a pure turn, back): the
    duration is the sum of Ruckig's per segment, the tip stops at every via pose, and the tip
    and joint limits hold across the via poses."""
    p0, r0, _ = line_goal(PANDA)
    poses = [rotated(p0, r0, (0.05, 0.0, 0.0), 0.0),
             rotated(p0, r0, (0.05, 0.08, -0.03), TURN),
             rotated(p0, r0, (0.05, 0.08, -0.03), -TURN, axis=(1.0, 0.0, 0.0)),
             (p0, quaternion(r0))]
    trajectory = plan_cartesian_goal(PANDA, None, PANDA.home, poses, settings=JERK_LIMITED,
                                     sample_period=PERIOD)
    knots = [(p0, r0)] + [(p, pinocchio.Quaternion(np.array(q)).toRotationMatrix())
                          for p, q in poses]
    durations = [ruckig_duration(*progress_limits(np.linalg.norm(b[0] - a[0]),
                                                  np.linalg.norm(pinocchio.log3(a[1].T @ b[1]))))
                 for a, b in zip(knots[:-1], knots[1:])]
    np.testing.assert_allclose(trajectory.knot_times[:, 0], np.cumsum([0.0] + durations),
                               rtol=1e-9)
    assert_tip_within_limits(trajectory)
    vias = trajectory.knot_times[1:-1, 0]
    speed = np.linalg.norm(np.diff(trajectory.target_positions, axis=0), axis=1) / np.diff(
        trajectory.times)
    middle = 0.5 * (trajectory.times[1:] + trajectory.times[:-1])
    for via in vias:  # at rest there, with zero acceleration: s ~ (t - via)^3 nearby
        near = np.abs(middle - via) < 1.5 * PERIOD
        assert speed[near].max() < 1e-3, speed[near]
    t, q, v = streamed(trajectory)
    assert np.all(joint_jerk(t, q, v) <= PANDA.max_jerk * FD)
    assert_continuous(t, q, v, PANDA.max_jerk)


# --- the joints' jerk --------------------------------------------------------------------------

def test_a_low_max_jerk_binds_and_stretches_the_time_law_uniformly():
    """max_jerk 300 rad/s^3: the joints need ~1,560 along the default 5 cm line, so time
    stretches by about (1560 / 300)^(1/3) (jerk falls as 1/k^3); the tip keeps its path."""
    _, _, goal = line_goal(PANDA, step=(0.05, 0.0, 0.0))
    free = plan_cartesian_goal(PANDA, None, PANDA.home, [goal], limits=limits(),
                               settings=JERK_LIMITED, sample_period=PERIOD)
    needed = joint_jerk(free.times, free.positions, free.velocities).max()
    assert needed > 300 * 1.5
    stretched = plan_cartesian_goal(PANDA, None, PANDA.home, [goal], limits=limits(300.0),
                                    settings=JERK_LIMITED, sample_period=PERIOD)
    k = stretched.duration / free.duration
    assert stretched.time_scale == pytest.approx(k, rel=1e-9)
    assert k == pytest.approx((needed / 300) ** (1 / 3), rel=0.01)
    t, q, v = streamed(stretched)
    peak = joint_jerk(t, q, v)
    assert np.all(peak <= 300 * FD) and peak.max() > 0.9 * 300, peak
    assert_continuous(t, q, v, 300.0)
    # the same path, s(t / k): the commanded tip at t k is the free one's at t
    sampled = np.interp(free.times * k, stretched.times, stretched.target_positions[:, 0])
    np.testing.assert_allclose(sampled, free.target_positions[:, 0], atol=1e-6)
    rejected = rejection([goal], limits=limits(300.0),
                         settings=CartesianSettings(interpolator="jerk_limited",
                                                    on_limit="reject"))
    assert rejected.reason == "jerk_limit"
    assert "over max_jerk 300 rad/s^3" in rejected.detail and "joint panda_joint" in \
        rejected.detail and "on_limit='reject'" in rejected.detail


def test_other_interpolators_do_not_check_the_joint_jerk():
    _, _, goal = line_goal(PANDA, step=(0.05, 0.0, 0.0))
    trajectory = plan_cartesian_goal(PANDA, None, PANDA.home, [goal], limits=limits(1.0),
                                     settings=CartesianSettings(interpolator="quintic"),
                                     sample_period=PERIOD)
    assert trajectory.time_scale == 1.0


# --- given times -------------------------------------------------------------------------------

def rejection(poses, times=None, settings=JERK_LIMITED, limits=None):
    with pytest.raises(GoalRejected) as caught:
        plan_cartesian_goal(PANDA, None, PANDA.home, poses, times, limits=limits,
                            settings=settings, sample_period=PERIOD)
    assert caught.value.reason in REASONS
    return caught.value


@pytest.mark.parametrize("seconds", [0.6, 2.0])
def test_given_times_the_limits_allow_are_honoured(seconds):
    _, _, goal = line_goal(PANDA, step=(0.05, 0.0, 0.0))
    trajectory = plan_cartesian_goal(PANDA, None, PANDA.home, [goal], [seconds],
                                     settings=JERK_LIMITED, sample_period=PERIOD)
    assert trajectory.duration == pytest.approx(seconds, rel=1e-12)
    assert trajectory.time_scale == 1.0
    assert_tip_within_limits(trajectory)


def test_given_times_too_short_are_stretched_to_the_shortest_or_rejected_naming_the_limit():
    p0, r0, _ = line_goal(PANDA)
    line = rotated(p0, r0, (0.05, 0.0, 0.0), 0.0)
    shortest = ruckig_duration(*progress_limits(0.05, 0.0))
    scaled = plan_cartesian_goal(PANDA, None, PANDA.home, [line], [0.3], settings=JERK_LIMITED,
                                 sample_period=PERIOD)
    assert scaled.duration == pytest.approx(shortest, rel=1e-9)
    assert scaled.time_scale == pytest.approx(shortest / 0.3, rel=1e-9)
    cases = [  # (the pose, settings beyond on_limit reject, reason, the limit named)
        (line, {}, "acceleration_limit", "max_linear_acceleration 1 m/s^2"),
        (line, {"max_linear_jerk": 5.0}, "jerk_limit", "max_linear_jerk 5 m/s^3"),
        (line, {"max_linear_velocity": 0.19, "max_linear_acceleration": 100.0},
         "velocity_limit", "max_linear_velocity 0.19 m/s"),
        (rotated(p0, r0, (0.0, 0.0, 0.0), 0.5), {"max_angular_jerk": 10.0}, "jerk_limit",
         "max_angular_jerk 10 rad/s^3"),
    ]
    for pose, extra, reason, named in cases:
        settings = CartesianSettings(interpolator="jerk_limited", on_limit="reject", **extra)
        error = rejection([pose], [0.3], settings)
        assert error.reason == reason and named in error.detail, error.detail
        assert "cannot be met" in error.detail and "segment 0" in error.detail


# --- brakes --------------------------------------------------------------------------------------

def moving_motion():
    """The panda moving on a jerk_limited joint plan, 0.2 s in: (motion, state time)."""
    q0 = PANDA.home
    joint = plan(np.stack([q0, q0 + [0.5, 0.3, 0.0, -0.3, 0.0, 0.3, 0.0]]),
                 method="jerk_limited", max_velocity=PANDA.max_velocity,
                 max_acceleration=PANDA.max_acceleration, max_jerk=PANDA.max_jerk)
    return Motion(q0, (Part(0.0, np.arange(7), joint),)), 0.2


@pytest.mark.parametrize("interpolator", ["jerk_limited", "quintic"])
def test_the_brake_before_a_line_from_a_moving_arm(interpolator):
    """jerk_limited: Ruckig's jerk-limited brake from the arm's acceleration, continuous, and
    the whole stream within max_jerk; quintic (the control): the brake at max_acceleration,
    whose acceleration steps at once."""
    motion, start = moving_motion()
    q, v, a = motion.sample(start)
    assert np.abs(v).max() > 1.0 and np.abs(a).max() > 1.0  # moving, and accelerating
    p, quat = tip_pose(PANDA, q)
    settings = CartesianSettings(interpolator=interpolator)
    planned = plan_cartesian_motion(PANDA, np.arange(7), motion, start,
                                    [(p + [0.0, 0.0, -0.05], quat)], None, "", "", limits(),
                                    settings, PERIOD)
    stopping, line = (part.trajectory for part in planned.parts)
    _, _, a_brake = stopping.sample([0.0])
    whole = Motion(PANDA.home, motion.parts + planned.parts)
    t, qs, vs = streamed(whole, start, before=0.05)
    peak = joint_jerk(t, qs, vs)
    if interpolator == "jerk_limited":
        assert stopping.method == "stop" and line.method == "jerk_limited"
        np.testing.assert_allclose(a_brake[0], a, atol=1e-9)  # the acceleration goes on
        assert np.all(peak <= PANDA.max_jerk * FD), peak
        assert_continuous(t, qs, vs, PANDA.max_jerk)
    else:
        assert np.abs(a_brake[0] - a).max() > 5.0  # it steps: a jerk of ~5000 in one tick
        assert peak.max() > PANDA.max_jerk.max() * FD
    assert planned.parts[1].start == pytest.approx(start + stopping.duration)
    np.testing.assert_allclose(line.sample([0.0])[1][0], 0.0)  # the line starts at rest


def test_a_cancel_of_a_jerk_limited_line_brakes_within_max_jerk():
    _, _, goal = line_goal(PANDA, step=(0.15, 0.0, 0.0), turn=TURN)
    line = plan_cartesian_goal(PANDA, None, PANDA.home, [goal], limits=limits(),
                               settings=JERK_LIMITED, sample_period=PERIOD)
    motion = Motion(PANDA.home, (Part(0.0, np.arange(7), line),))
    cancel = 0.3  # into the line, moving
    assert np.abs(motion.sample(cancel)[1]).max() > 0.1
    braked = brake_motion(motion, cancel, limits(), jerk_limited=True)
    assert braked.parts[0].trajectory.method == "stop"
    whole = Motion(PANDA.home, motion.parts + braked.parts)
    t, q, v = streamed(whole, cancel, before=0.05)
    assert np.all(joint_jerk(t, q, v) <= PANDA.max_jerk * FD)
    assert_continuous(t, q, v, PANDA.max_jerk)
    assert np.all(v[-1] == 0.0)


# --- total ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["max_linear_jerk", "max_angular_jerk"])
def test_the_jerk_parameters_refuse_bad_values_and_default_to_the_settings(name):
    context = robot_context(PANDA)
    for value in (math.nan, math.inf, -math.inf, 1e308, 1e30, 0.0, -1.0, 2**70, "1", True,
                  [1.0], None):
        assert refusal(name, value, context) is not None, value
    assert refusal(name, 1e-3, context) is None
    assert TABLE[name].default == getattr(CartesianSettings(), name)
    for value in (math.nan, 0.0, -1.0):
        with pytest.raises(ValueError, match=name):
            CartesianSettings(interpolator="jerk_limited", **{name: value})
    with pytest.raises(ValueError, match="finite"):
        CartesianSettings(interpolator="jerk_limited", **{name: math.inf})


def test_tiny_and_still_segments_last_at_least_a_millisecond():
    p0, r0, _ = line_goal(PANDA)
    for step in (1e-13, 1e-15):  # Ruckig finds no profile at the second's limits itself
        trajectory = plan_cartesian_goal(PANDA, None, PANDA.home,
                                         [rotated(p0, r0, (step, 0.0, 0.0), 0.0)],
                                         settings=JERK_LIMITED, sample_period=PERIOD)
        assert trajectory.duration == pytest.approx(MIN_SEGMENT_DURATION)
    poses = [rotated(p0, r0, (0.03, 0.0, 0.0), 0.0)] * 2 + [(p0, quaternion(r0))]
    trajectory = plan_cartesian_goal(PANDA, None, PANDA.home, poses, settings=JERK_LIMITED,
                                     sample_period=PERIOD)
    steps = np.diff(trajectory.knot_times[:, 0])
    assert steps[1] == pytest.approx(MIN_SEGMENT_DURATION)  # the repeated pose
    assert np.all(joint_jerk(trajectory.times, trajectory.positions, trajectory.velocities)
                  <= PANDA.max_jerk * FD)


def test_random_small_segments_at_random_limits_plan_near_the_optimum():
    """Lines of 0.1 um..1 mm at Cartesian limits drawn from the parameters' ranges, and lines of
    0.1..100 um at brisk ones (seeded): each plans, and lasts the time-optimal duration in
    closed form (or the 1 ms floor), never less and at most 0.2 % more. (Ruckig finds no profile
    itself for a few of the second kind, whose progress limits are ~1e4..1e10 1/s^n: then the
    law is planned in time units of its own duration.)"""
    rng = np.random.default_rng(12)
    p0, r0, _ = line_goal(PANDA)
    broad = [(10 ** rng.uniform(-7, -3), *10 ** rng.uniform([-3, -3, -3], [1, 2, 5]))
             for _ in range(50)]
    brisk = [(10 ** rng.uniform(-7, -4), 0.25, *10 ** rng.uniform([0, 3.5], [2, 5]))
             for _ in range(200)]
    for length, v, a, j in broad + brisk:
        settings = CartesianSettings(interpolator="jerk_limited", max_linear_velocity=v,
                                     max_linear_acceleration=a, max_linear_jerk=j)
        direction = rng.normal(size=3)
        step = length * direction / np.linalg.norm(direction)
        trajectory = plan_cartesian_goal(PANDA, None, PANDA.home,
                                         [rotated(p0, r0, step, 0.0)], settings=settings,
                                         sample_period=0.01)
        optimum = max(float(rest_to_rest_duration(1.0, v / length, a / length, j / length)),
                      MIN_SEGMENT_DURATION)
        assert optimum * (1 - 1e-9) <= trajectory.duration <= optimum * 1.002, (length, v, a, j)
