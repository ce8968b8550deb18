"""The parameter table, in-process (no ROS): its rules (property-tested), its defaults for
every robot, and what is rendered from it (the README's table, config/default.yaml), against
the core's own defaults."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from trajectory_server.cartesian import CartesianSettings
from trajectory_server.interpolation import METHODS
from trajectory_server.motion import Settings
from trajectory_server.parameters import (ACCELERATION_FLOOR, CARTESIAN_NUMBERS, SCALING_FLOOR,
                                          TABLE, VELOCITY_FLOOR, FromRobot, default_yaml,
                                          per_joint, readme_table, refusal, robot_context)
from trajectory_server.robot import ROBOT_NAMES, load_robot

ROOT = Path(__file__).resolve().parent.parent
ROBOTS = {name: load_robot(name) for name in ROBOT_NAMES}
PANDA = ROBOTS["panda"]

scalars = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats()
           | st.text(max_size=12) | st.binary(max_size=4))
values = scalars | st.lists(scalars, max_size=9) | st.lists(st.floats(), max_size=9)


@st.composite
def contexts(draw):
    """A robot driving some of its joints, in any order."""
    robot = ROBOTS[draw(st.sampled_from(ROBOT_NAMES))]
    names = draw(st.permutations(robot.joint_names))
    names = names[:draw(st.integers(1, len(names)))]
    return robot, robot_context(robot, names)


@settings(max_examples=400, deadline=None)
@given(name=st.sampled_from(sorted(TABLE)), value=values, robot_and_context=contexts())
def test_rules_never_raise_and_every_refusal_names_the_parameter(name, value,
                                                                 robot_and_context):
    _, context = robot_and_context
    reason = refusal(name, value, context)
    assert reason is None or (isinstance(reason, str) and reason.startswith(f"{name}: "))
    if value is None:  # a deletion
        assert reason is not None


@given(name=st.text(max_size=20), value=values)
def test_a_name_that_is_no_parameter_is_refused(name, value):
    if name in TABLE or (name == "use_sim_time" and value is False):
        return
    assert refusal(name, value, robot_context(PANDA)) is not None


@pytest.mark.parametrize("value, refused", [(False, False), (True, True)])
def test_sim_time_is_refused(value, refused):
    assert (refusal("use_sim_time", value, robot_context(PANDA)) is not None) == refused


@settings(max_examples=200, deadline=None)
@given(robot_and_context=contexts())
def test_every_default_is_valid_for_every_robot_and_joint_selection(robot_and_context):
    robot, context = robot_and_context
    for spec in TABLE.values():
        value = spec.default_value(context)
        assert spec.problem(value, context) is None, (spec.name, value)
        assert value is not None
    index = [robot.joint_names.index(n) for n in context.joint_names]
    assert TABLE["max_velocity"].default_value(context) == robot.max_velocity[index].tolist()
    assert TABLE["initial_positions"].default_value(context) == robot.home[index].tolist()


@settings(max_examples=300, deadline=None)
@given(robot_and_context=contexts(), data=st.data())
def test_limits_are_accepted_exactly_between_the_floor_and_the_robots_ceiling(
        robot_and_context, data):
    robot, context = robot_and_context
    index = [robot.joint_names.index(n) for n in context.joint_names]
    for name, floor, ceiling in (("max_velocity", VELOCITY_FLOOR, robot.max_velocity[index]),
                                 ("max_acceleration", ACCELERATION_FLOOR,
                                  robot.max_acceleration[index])):
        limits = data.draw(st.lists(st.floats() | st.sampled_from([floor, *ceiling]),
                                    min_size=len(index), max_size=len(index)))
        ok = all(floor <= v <= c for v, c in zip(limits, ceiling))  # False for NaN, inf
        reason = refusal(name, limits, context)
        assert (reason is None) == ok, (limits, reason)
        if not ok:
            k = next(k for k, (v, c) in enumerate(zip(limits, ceiling)) if not floor <= v <= c)
            assert context.joint_names[k] in reason  # the first bad joint, named
        wrong = data.draw(st.integers(0, 9).filter(lambda n: n != len(index)))
        assert refusal(name, [1.0] * wrong, context) is not None


@settings(max_examples=300, deadline=None)
@given(value=st.floats() | st.sampled_from([0.0, ACCELERATION_FLOOR, 7.5, 7.5000001]))
def test_one_blend_acceleration_is_zero_or_within_every_joints_ceiling(value):
    context = robot_context(PANDA)
    ok = value == 0 or ACCELERATION_FLOOR <= value <= PANDA.max_acceleration.min()
    for form in (value, [value], [value] * 7):
        assert (refusal("blend_acceleration", form, context) is None) == ok, form
    assert refusal("blend_acceleration", [value] * 3, context) is not None


@pytest.mark.parametrize("value, expected", [(5, [5.0] * 3), ([2.5], [2.5] * 3),
                                             ([1, 2, 3], [1.0, 2.0, 3.0])])
def test_per_joint_broadcasts_one_value(value, expected):
    assert per_joint(value, 3) == expected


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_initial_positions_are_accepted_exactly_within_the_joint_limits(data):
    context = robot_context(PANDA)
    q = data.draw(st.lists(st.floats(-4, 4) | st.floats(), min_size=7, max_size=7))
    ok = bool(np.all((np.array(q) >= PANDA.lower) & (np.array(q) <= PANDA.upper)))
    assert (refusal("initial_positions", q, context) is None) == ok


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(["velocity_scaling", "acceleration_scaling"]),
       value=st.floats() | st.integers(-3, 3) | st.sampled_from([SCALING_FLOOR, 1.0]))
def test_scaling_is_a_factor_of_at_most_one_and_at_least_the_floor(name, value):
    ok = SCALING_FLOOR <= value <= 1
    assert (refusal(name, value, robot_context(PANDA)) is None) == ok


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(n for n, s in TABLE.items() if s.type == "double")),
       value=st.floats() | st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308]))
def test_an_accepted_double_is_finite(name, value):
    if refusal(name, value, robot_context(PANDA)) is None:
        assert math.isfinite(value)


@given(value=st.integers(-10, 200) | st.floats(0, 100) | st.booleans())
def test_thread_priority_is_an_integer_from_0_to_99(value):
    ok = type(value) is int and 0 <= value <= 99
    assert (refusal("thread_priority", value, robot_context(PANDA)) is None) == ok


def test_frames_joints_and_words():
    context = robot_context(PANDA)
    assert refusal("tip_frame", "panda_link8", context) is None
    assert refusal("tip_frame", "", context) is None  # the robot's
    assert "nowhere" in refusal("tip_frame", "nowhere", context)
    assert "elbow" in refusal("joint_names", ["panda_joint1", "elbow"], context)
    assert "duplicates" in refusal("joint_names", ["panda_joint1"] * 2, context)
    assert refusal("joint_names", [], context) is not None
    for method in METHODS:
        assert refusal("interpolator", method, context) is None
    assert refusal("interpolator", "bezier", context) is not None
    assert refusal("on_limit", "clip", context) is not None
    assert refusal("synchronize", 1, context) is not None


# --- agreement ---------------------------------------------------------------------------------

def test_robot_and_joint_names_come_first():
    """The node resolves the others' defaults and rules from these two."""
    assert list(TABLE)[:2] == ["robot", "joint_names"]


def test_types_say_what_the_defaults_are():
    python_type = {"double": float, "integer": int, "bool": bool, "string": str}
    for spec in TABLE.values():
        if spec.type in python_type and not isinstance(spec.default, FromRobot):
            assert type(spec.default) is python_type[spec.type], spec.name


def test_defaults_agree_with_the_cores_settings():
    cartesian = CartesianSettings()
    floats = [f.name for f in dataclasses.fields(CartesianSettings) if f.type in (float, "float")
              and f.name != "max_duration"]  # shared with Settings, checked below
    assert sorted(floats) == sorted(CARTESIAN_NUMBERS)
    for name in CARTESIAN_NUMBERS:
        assert TABLE[name].default == getattr(cartesian, name), name
    core = Settings()
    for field in dataclasses.fields(Settings):
        if field.name != "blend_acceleration":  # None there: the table's 0.0
            assert TABLE[field.name].default == getattr(core, field.name), field.name
    assert TABLE["blend_acceleration"].default == 0.0 and core.blend_acceleration is None


def test_the_readme_holds_the_table():
    readme = (ROOT / "README.md").read_text()
    assert readme_table() in readme, "python -m trajectory_server.parameters readme"
    for spec in TABLE.values():
        assert readme.count(f"| `{spec.name}` |") == 1


def test_config_default_yaml_is_the_tables():
    text = (ROOT / "config" / "default.yaml").read_text()
    assert text == default_yaml(), "python -m trajectory_server.parameters yaml"
    loaded = yaml.safe_load(text)["/**"]["ros__parameters"]
    literal = {name: spec.default for name, spec in TABLE.items()
               if not isinstance(spec.default, FromRobot)}
    assert loaded == literal
    assert all(type(loaded[name]) is type(value) for name, value in literal.items())
