"""Messages from `ros2 topic pub` style YAML, their dicts, and errors that name the field path."""

import math
import re

import pytest
import yaml
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point32, PoseStamped, PoseWithCovarianceStamped
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool, Byte, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from type_description_interfaces.msg import IndividualTypeDescription

from trajectory_server.messages import fill_message, message_from_yaml, message_to_dict

README_YAML = "{joint_names: [a, b], points: [{positions: [0.1, 0.2], time_from_start: {sec: 2}}]}"


def test_joint_trajectory_from_the_documented_yaml():
    trajectory = message_from_yaml(JointTrajectory, README_YAML)
    assert trajectory.joint_names == ["a", "b"]
    assert len(trajectory.points) == 1
    point = trajectory.points[0]
    assert list(point.positions) == [0.1, 0.2]
    assert point.time_from_start.sec == 2 and point.time_from_start.nanosec == 0
    assert list(point.velocities) == [] and trajectory.header == Header()


def test_integers_are_accepted_for_doubles():
    point = message_from_yaml(JointTrajectoryPoint, "{positions: [1, 2.5, -3]}")
    assert list(point.positions) == [1.0, 2.5, -3.0]
    pose = message_from_yaml(PoseStamped, "{pose: {position: {x: 2}}}")
    assert pose.pose.position.x == 2.0 and type(pose.pose.position.x) is float


def test_exponent_floats_without_a_dot_or_sign_are_numbers():
    # YAML 1.1 reads 1e-3 and 1.0e3 as strings; ros2 topic pub still takes them, via float().
    point = message_from_yaml(JointTrajectoryPoint, "{positions: [1e-3, 1.0e3, -2E+2, .inf]}")
    assert list(point.positions) == [0.001, 1000.0, -200.0, math.inf]


def test_nested_header():
    trajectory = message_from_yaml(
        JointTrajectory, "{header: {stamp: {sec: 1, nanosec: 5}, frame_id: tag}}")
    assert trajectory.header == Header(stamp=Time(sec=1, nanosec=5), frame_id="tag")


def test_velocities_and_accelerations():
    trajectory = message_from_yaml(JointTrajectory, """
        joint_names: [a, b]
        points:
          - {positions: [0, 0], velocities: [0, 0], accelerations: [1, -1]}
          - positions: [0.5, 1]
            velocities: [0.25, 0.5]
            accelerations: [0, 0.0]
            time_from_start: {sec: 1, nanosec: 500000000}
    """)
    first, second = trajectory.points
    assert list(first.accelerations) == [1.0, -1.0] and first.time_from_start == Duration()
    assert list(second.velocities) == [0.25, 0.5] and list(second.accelerations) == [0.0, 0.0]
    assert second.time_from_start == Duration(sec=1, nanosec=500_000_000)


def test_joint_state():
    state = message_from_yaml(
        JointState, "{header: {frame_id: base}, name: [j1, j2], position: [0.5, 1], effort: []}")
    assert state.header.frame_id == "base" and state.name == ["j1", "j2"]
    assert list(state.position) == [0.5, 1.0]
    assert list(state.velocity) == [] and list(state.effort) == []


def test_pose_stamped():
    pose = message_from_yaml(PoseStamped, """
        header: {stamp: {sec: 3}, frame_id: map}
        pose: {position: {x: 1, y: 2.5, z: -3}, orientation: {w: 1.0}}
    """)
    assert pose.header.frame_id == "map" and pose.header.stamp.sec == 3
    position, orientation = pose.pose.position, pose.pose.orientation
    assert (position.x, position.y, position.z) == (1.0, 2.5, -3.0)
    assert (orientation.x, orientation.y, orientation.z, orientation.w) == (0.0, 0.0, 0.0, 1.0)


@pytest.mark.parametrize("text", ["", "{}", "null", "# nothing\n"])
def test_empty_yaml_gives_a_default_message(text):
    assert message_from_yaml(JointTrajectory, text) == JointTrajectory()


def round_trip_messages():
    trajectory = message_from_yaml(JointTrajectory, README_YAML)
    trajectory.header = Header(stamp=Time(sec=7, nanosec=9), frame_id="base")
    trajectory.points.append(JointTrajectoryPoint(
        positions=[1.0, -2.0], velocities=[0.5, 0.0], accelerations=[0.0, 1e-3],
        effort=[3.0, 4.0], time_from_start=Duration(sec=4, nanosec=250)))
    covariance = PoseWithCovarianceStamped()
    covariance.pose.covariance[::7] = 0.01
    covariance.pose.pose.orientation.w = 1.0
    image = Image(height=1, width=3, encoding="mono8", step=3, data=[0, 128, 255])
    return [trajectory, JointState(name=["j"], position=[math.pi]), covariance, image,
            Byte(data=b"\x07"), Point32(x=0.1, y=-2.5, z=1e30)]


@pytest.mark.parametrize("message", round_trip_messages(), ids=lambda m: type(m).__name__)
def test_round_trip_through_dict_and_yaml(message):
    values = message_to_dict(message)
    assert fill_message(type(message)(), values) == message
    assert message_from_yaml(type(message), yaml.safe_dump(values)) == message


def test_message_to_dict_gives_plain_values():
    values = message_to_dict(round_trip_messages()[0])
    assert values["header"] == {"stamp": {"sec": 7, "nanosec": 9}, "frame_id": "base"}
    assert values["points"][0] == {"positions": [0.1, 0.2], "velocities": [], "accelerations": [],
                                   "effort": [], "time_from_start": {"sec": 2, "nanosec": 0}}
    covariance = message_to_dict(round_trip_messages()[2])["pose"]["covariance"]
    assert type(covariance) is list and type(covariance[0]) is float
    assert message_to_dict(Byte(data=b"\x07")) == {"data": 7}


def test_fill_message_keeps_unnamed_fields_and_rebuilds_named_nested_messages():
    trajectory = JointTrajectory(joint_names=["a"], header=Header(stamp=Time(sec=5), frame_id="x"))
    assert fill_message(trajectory, {"header": {"frame_id": "y"}}) is trajectory
    assert trajectory.joint_names == ["a"]
    assert trajectory.header == Header(frame_id="y")  # stamp rebuilt, as set_message_fields does


def test_fill_message_takes_a_message_as_a_field_value():
    header = Header(frame_id="map")
    pose = fill_message(PoseStamped(), {"header": header})
    assert pose.header == header and pose.header is not header


def test_fill_message_sets_nothing_when_a_value_is_wrong():
    trajectory = JointTrajectory(joint_names=["x"])
    with pytest.raises(ValueError, match=r"^points: expected a list"):
        fill_message(trajectory, {"joint_names": ["a"], "points": 5})
    assert trajectory.joint_names == ["x"]


@pytest.mark.parametrize("message_type, text, expected", [
    (JointTrajectory, "{points: [{time_from_start: {sec: 1.5}}]}",
     "points[0].time_from_start.sec: expected an integer, got 1.5"),
    (JointTrajectory, "{jont_names: [a]}",
     "jont_names: unknown field; trajectory_msgs/msg/JointTrajectory has header, joint_names, "
     "points"),
    (JointTrajectory, "{points: [{}, {positons: [1]}]}", "points[1].positons: unknown field"),
    (JointTrajectory, "{points: [{positions: [0.1, fast]}]}",
     "points[0].positions[1]: expected a number, got 'fast'"),
    (JointTrajectory, "{header: {stamp: {sec: '2'}}}",
     "header.stamp.sec: expected an integer, got '2'"),
    (JointTrajectory, "{points: [{time_from_start: {sec: true}}]}",
     "points[0].time_from_start.sec: expected an integer, got True"),
    (JointTrajectory, "{joint_names: {a: 1}}", "joint_names: expected a list, got {'a': 1}"),
    (JointTrajectory, "{points: [{positions: 0.1}]}",
     "points[0].positions: expected a list, got 0.1"),
    (JointTrajectory, "{joint_names: [a, 5]}", "joint_names[1]: expected a string, got 5"),
    (JointTrajectory, "{header: [1, 2]}",
     "header: expected a mapping of std_msgs/msg/Header fields, got [1, 2]"),
    (JointTrajectory, "{points: [[0.1]]}",
     "points[0]: expected a mapping of trajectory_msgs/msg/JointTrajectoryPoint fields"),
    (JointTrajectory, "{header: {stamp: {nanosec: -1}}}",
     "header.stamp.nanosec: -1 is outside the uint32 range [0, 4294967295]"),
    (JointState, "{position: [1, '2']}", "position[1]: expected a number, got '2'"),
    (PoseStamped, "{pose: {orientation: {w: one}}}", "pose.orientation.w: expected a number"),
    (PoseWithCovarianceStamped, "{pose: {covariance: [1, 2]}}",
     "pose.covariance: expected 36 values, got 2"),
    (ParameterDescriptor, "{integer_range: [{}, {}]}", "integer_range: expected at most 1 values"),
    (IndividualTypeDescription, f"{{type_name: {'x' * 256}}}",
     "type_name: expected at most 255 characters, got 256"),
    (Point32, "{x: 1.0e+39}", "x: 1e+39 is outside the float32 range"),
    (Bool, "{data: 1}", "data: expected a boolean (true or false), got 1"),
    (Byte, "{data: 256}", "data: 256 is outside the octet range [0, 255]"),
    (JointTrajectory, "[1, 2]",
     "expected a mapping of trajectory_msgs/msg/JointTrajectory fields, got [1, 2]"),
    (JointTrajectory, "hello", "expected a mapping of trajectory_msgs/msg/JointTrajectory fields"),
    (JointTrajectory, "{joint_names: [a, b}", "invalid YAML"),
])
def test_bad_values_name_the_field_path(message_type, text, expected):
    with pytest.raises(ValueError, match="^" + re.escape(expected)):
        message_from_yaml(message_type, text)


def test_integer_range_accepts_its_limits():
    descriptor = message_from_yaml(
        ParameterDescriptor, "{integer_range: [{from_value: -9223372036854775808}]}")
    assert descriptor.integer_range == [IntegerRange(from_value=-2**63)]
