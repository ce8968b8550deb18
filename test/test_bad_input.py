"""Every kind of bad input raises TrajectoryError (a ValueError) that names what failed."""

import numpy as np
import pytest

from trajectory_server.interpolation import TrajectoryError, plan

Q = np.array([[0.0, 1.0], [0.5, 1.5], [1.0, 1.0]])
T = [0.0, 1.0, 2.0]


def rejected(**kwargs):
    args = dict(positions=Q, times=T)
    args.update(kwargs)
    with pytest.raises(TrajectoryError) as error:
        plan(**args)
    assert isinstance(error.value, ValueError)
    return error.value


def test_fewer_than_two_knots():
    e = rejected(positions=[[0.0, 1.0]], times=[0.0])
    assert e.field == "positions" and "at least 2 knots" in str(e)


@pytest.mark.parametrize("kwargs, field", [
    (dict(times=[0.0, 1.0]), "times"),
    (dict(velocities=np.zeros((3, 3)), method="cubic"), "velocities"),
    (dict(accelerations=np.zeros((2, 2))), "accelerations"),
    (dict(positions=np.zeros((3, 2, 2))), "positions"),
    (dict(max_velocity=[1.0, 1.0, 1.0]), "max_velocity"),
    (dict(blend_acceleration=[1.0, 2.0, 3.0], method="lspb"), "blend_acceleration"),
])
def test_shapes_that_do_not_match(kwargs, field):
    e = rejected(**kwargs)
    assert e.field == field and "shape" in str(e)


@pytest.mark.parametrize("field", ["positions", "times", "velocities", "accelerations"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_names_field_knot_and_joint(field, bad):
    values = {"positions": Q.copy(), "times": np.array(T), "velocities": np.zeros_like(Q),
              "accelerations": np.zeros_like(Q)}
    if field == "times":
        values[field][2] = bad
    else:
        values[field][2, 1] = bad
    e = rejected(method="quintic", **values)
    assert e.field == field and e.index == 2 and "not finite" in str(e)
    if field != "times":
        assert e.joint == 1 and "knot 2, joint 1" in str(e)


def test_times_must_start_at_zero():
    e = rejected(times=[0.5, 1.0, 2.0])
    assert e.field == "times" and e.index == 0 and "must be 0" in str(e)


@pytest.mark.parametrize("times", [[0.0, 1.0, 1.0], [0.0, 2.0, 1.0], [0.0, -1.0, 1.0]])
def test_times_must_increase_strictly(times):
    e = rejected(times=times)
    assert e.field == "times" and e.index in (1, 2) and "increase strictly" in str(e)


def test_unknown_method():
    e = rejected(method="bezier")
    assert e.field == "method" and "bezier" in str(e) and "quintic" in str(e)


@pytest.mark.parametrize("field", ["max_velocity", "max_acceleration"])
@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_limits_must_be_positive(field, bad):
    e = rejected(**{field: [1.0, bad]})
    assert e.field == field and e.joint == 1 and "positive" in str(e)


def test_infinite_limit_means_unlimited():
    traj = plan(Q, T, max_velocity=[np.inf, 1e9], max_acceleration=np.inf, on_limit="reject")
    assert traj.time_scale == 1.0


def test_infeasible_lspb_acceleration():
    e = rejected(method="lspb", blend_acceleration=0.1)
    assert e.reason == "infeasible_blend" and e.field == "blend_acceleration"
    assert "minimum that works" in str(e) and e.limit > 0.1


def test_blend_acceleration_above_the_limit():
    e = rejected(method="lspb", blend_acceleration=10.0, max_acceleration=5.0)
    assert e.reason == "acceleration_limit" and e.joint == 0 and e.limit == 5.0


@pytest.mark.parametrize("method, kwargs, field", [
    ("quintic", dict(), "max_velocity"),
    ("quintic", dict(max_velocity=1.0), "max_acceleration"),
    ("lspb", dict(max_velocity=1.0), "max_acceleration"),
    ("quintic", dict(max_velocity=[1.0, np.inf], max_acceleration=[1.0, np.inf],
                     synchronize=False), "max_velocity"),
])
def test_times_none_without_the_limits_it_needs(method, kwargs, field):
    e = rejected(times=None, method=method, **kwargs)
    assert e.reason == "missing_limit" and e.field == field


def test_times_none_unlimited_joint_follows_the_limited_ones():
    traj = plan(Q, None, max_velocity=[1.0, np.inf], max_acceleration=[1.0, np.inf])
    assert traj.duration > 0 and np.isfinite(traj.duration)


@pytest.mark.parametrize("method, kwargs, field", [
    ("linear", dict(velocities=np.zeros_like(Q)), "velocities"),
    ("lspb", dict(velocities=np.zeros_like(Q), blend_acceleration=10.0), "velocities"),
    ("cubic", dict(accelerations=np.zeros_like(Q)), "accelerations"),
    ("spline", dict(velocities=np.ones_like(Q)), "velocities"),
    ("cubic", dict(pass_through=True), "pass_through"),
])
def test_inputs_a_method_does_not_use_are_not_silently_dropped(method, kwargs, field):
    e = rejected(method=method, **kwargs)
    assert e.field == field


@pytest.mark.parametrize("kwargs, field", [(dict(via_velocities="average"), "via_velocities"),
                                           (dict(on_limit="clamp"), "on_limit")])
def test_unknown_options(kwargs, field):
    assert rejected(**kwargs).field == field


@pytest.mark.parametrize("step", [1e-300, 5e-324, 1e-13])
def test_segments_shorter_than_a_picosecond(step):
    """1 / h^2 of such a segment leaves floating point: refused, naming the knot."""
    e = rejected(times=[0.0, 1.0, 1.0 + step] if step > 1e-16 else [0.0, step, 2.0])
    assert e.field == "times" and e.index in (1, 2) and "less than 1e-12 s" in str(e)


def test_lspb_blends_for_a_move_beyond_the_core_range_are_not_searched():
    """1e300 rad in 1 s at a given blend acceleration: the end blend would need 4e300 rad/s^2,
    beyond what the blend formulas compute; the position is beyond CORE_RANGE (1e12) and
    refused before any blend is searched."""
    e = rejected(positions=[0.0, 1e300], times=[0.0, 1.0], method="lspb",
                 blend_acceleration=1.0, max_acceleration=10.0)
    assert (e.reason, e.field, e.index, e.value, e.limit) == ("invalid_input", "positions", 1,
                                                               1e300, 1e12)


def test_lspb_from_rest_beyond_the_largest_stretch_is_a_limit_not_the_start_state():
    """1 rad in 1 us needs a stretch of ~1e6, beyond the planner's 1000x: from rest that is the
    velocity limit (`start_state` is for a moving start, which braking helps)."""
    e = rejected(positions=[0.0, 1.0], times=[0.0, 1e-6], method="lspb", max_velocity=1.0,
                 max_acceleration=10.0)
    assert e.reason in ("velocity_limit", "infeasible_blend") and e.field == "times"
