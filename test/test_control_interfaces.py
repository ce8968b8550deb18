"""control_msgs as the node gets it (trajectory_server.control): the wire types of upstream's
control_msgs 5.x (Jazzy), checked by their type hashes; messages that come back equal from rclpy's
serializer and that rosbags decodes from a recording (so an MCAP schema is found for them); and
the FollowJointTrajectory action and QueryTrajectoryState service between two processes over
DDS. In a pip venv this is the package run.py built; where it could not be built, the tests that
need it are skipped with control.MISSING as their reason."""

import ast
import dataclasses
import json
import os
import subprocess
import sys
import textwrap
import time
from array import array
from pathlib import Path

import numpy as np
import pytest
from conftest import stop_server

from trajectory_server import control

ROOT = Path(__file__).resolve().parents[1]
needs_control = pytest.mark.skipif(control.MISSING is not None, reason=str(control.MISSING))

# From upstream's generated share/control_msgs/**/*.json (control_msgs 5.x, Jazzy). The action's
# hash covers the type descriptions it refers to: JointTolerance and JointComponentTolerance too.
UPSTREAM_TYPE_HASHES = {
    "control_msgs/action/FollowJointTrajectory":
        "RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    "control_msgs/msg/JointTrajectoryControllerState":
        "RIHS01_51d8dd89cc624cbe9daaeeb4d80d6de9b86168ffdc3be41fefc0953e3c26e480",
    "control_msgs/srv/QueryTrajectoryState":
        "RIHS01_4a0935dffef18bc5b9e101c9d03d84e681ecd4cebd724b8f11fde008751a325a",
}


def control_msgs_share():
    """share/control_msgs beside the control_msgs that was imported (system's or venv's):
    <prefix>/lib/python3.X/site-packages/control_msgs -> <prefix>/share/control_msgs."""
    import control_msgs
    return Path(control_msgs.__file__).resolve().parents[4] / "share" / "control_msgs"


def as_data(msg):
    """A message (rclpy's or rosbags') as nested plain Python values, to compare field by field."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: as_data(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if dataclasses.is_dataclass(msg):  # rosbags' (its __msgtype__ field is no message field)
        return {field.name: as_data(getattr(msg, field.name)) for field in dataclasses.fields(msg)
                if not field.name.startswith("__")}
    if isinstance(msg, (list, tuple, array, np.ndarray)):
        return [as_data(item) for item in msg]
    return msg.item() if isinstance(msg, np.generic) else msg


def point(positions, velocities=(), accelerations=(), seconds=0.0):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint
    return JointTrajectoryPoint(
        positions=list(positions), velocities=list(velocities),
        accelerations=list(accelerations),
        time_from_start=Duration(sec=int(seconds), nanosec=round(seconds % 1 * 1e9)))


def multi_dof_point():
    from geometry_msgs.msg import Quaternion, Transform, Twist, Vector3
    from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint
    half = np.sqrt(0.5)
    return MultiDOFJointTrajectoryPoint(
        transforms=[Transform(translation=Vector3(x=1.0, y=-2.0, z=0.5),
                              rotation=Quaternion(x=0.0, y=0.0, z=half, w=half))],
        velocities=[Twist(linear=Vector3(x=0.25))], accelerations=[Twist()])


def controller_state():
    """A JointTrajectoryControllerState with every field set to something not its default."""
    state = control.JointTrajectoryControllerState(
        joint_names=["joint_a", "joint_b"], multi_dof_joint_names=["base"],
        reference=point([0.1, -0.2], [0.3, 0.0], [1.5, -2.0], 1.25),
        feedback=point([0.09, -0.19], [0.29, 0.01]), error=point([0.01, -0.01]),
        output=point([0.1, -0.2], [0.3, 0.0]), multi_dof_reference=multi_dof_point(),
        multi_dof_feedback=multi_dof_point(), speed_scaling_factor=0.75)
    state.header.stamp.sec, state.header.stamp.nanosec = 1_700_000_000, 123_456_789
    state.header.frame_id = "base_link"
    return state


def goal():
    """A FollowJointTrajectory goal as MoveIt sends one (p, v, a at every point) plus tolerances
    of both kinds and a goal time tolerance."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    fjt = control.FollowJointTrajectory.Goal()
    fjt.trajectory.joint_names = ["joint_a", "joint_b"]
    fjt.trajectory.points = [point([0.0, 0.5], [0.0, 0.0], [0.0, 0.0]),
                             point([0.4, 0.1], [0.2, -0.1], [0.0, 0.0], 1.5),
                             point([0.8, -0.3], [0.0, 0.0], [0.0, 0.0], 3.0)]
    fjt.multi_dof_trajectory = MultiDOFJointTrajectory(joint_names=["base"],
                                                       points=[multi_dof_point()])
    fjt.path_tolerance = [control.JointTolerance(name="joint_a", position=0.05, velocity=-1.0),
                          control.JointTolerance(name="joint_b", acceleration=2.5)]
    fjt.goal_tolerance = [control.JointTolerance(name="joint_b", position=0.01)]
    fjt.component_path_tolerance = [control.JointComponentTolerance(
        joint_name="base", component=control.JointComponentTolerance.ROTATION, position=0.1)]
    fjt.component_goal_tolerance = [control.JointComponentTolerance(
        joint_name="base", component=control.JointComponentTolerance.Z_AXIS, velocity=0.2)]
    fjt.goal_time_tolerance = Duration(sec=0, nanosec=500_000_000)
    return fjt


def messages():
    fjt = control.FollowJointTrajectory
    query = control.QueryTrajectoryState
    feedback = fjt.Feedback(joint_names=["joint_a"], desired=point([0.2]), actual=point([0.1]),
                            error=point([0.1]), multi_dof_joint_names=["base"],
                            multi_dof_desired=multi_dof_point())
    feedback.header.frame_id = "world"
    return {
        "goal": goal(),
        "result": fjt.Result(error_code=fjt.Result.GOAL_TOLERANCE_VIOLATED,
                             error_string="joint_b: |0.02| > 0.01 rad"),
        "feedback": feedback,
        "controller state": controller_state(),
        "tolerance": control.JointTolerance(name="joint_a", position=0.1, velocity=0.2,
                                            acceleration=0.3),
        "query request": query.Request(),
        "query response": query.Response(success=True, message="", name=["joint_a", "joint_b"],
                                         position=[0.1, 0.2], velocity=[0.0, -0.5],
                                         acceleration=[1.0, 0.0]),
    }


@needs_control
@pytest.mark.parametrize("name", UPSTREAM_TYPE_HASHES)
def test_generated_type_hash_is_upstreams(name):
    _, kind, type_name = name.split("/")
    description = json.loads((control_msgs_share() / kind / f"{type_name}.json").read_text())
    hashes = {entry["type_name"]: entry["hash_string"] for entry in description["type_hashes"]}
    assert hashes[name] == UPSTREAM_TYPE_HASHES[name]


@needs_control
def test_constants_are_upstreams():
    result, component = control.FollowJointTrajectory.Result, control.JointComponentTolerance
    assert (result.SUCCESSFUL, result.INVALID_GOAL, result.INVALID_JOINTS,
            result.OLD_HEADER_TIMESTAMP, result.PATH_TOLERANCE_VIOLATED,
            result.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)
    assert (component.X_AXIS, component.Y_AXIS, component.Z_AXIS, component.TRANSLATION,
            component.ROTATION) == (1, 2, 3, 4, 5)


@needs_control
@pytest.mark.parametrize("name", ["goal", "result", "feedback", "controller state", "tolerance",
                                  "query request", "query response"])
def test_message_survives_serialization(name):
    from rclpy.serialization import deserialize_message, serialize_message
    msg = messages()[name]
    data = serialize_message(msg)
    assert as_data(deserialize_message(data, type(msg))) == as_data(msg)


@needs_control
def test_recorded_controller_state_has_a_schema_that_rosbags_decodes(tmp_path):
    """The MCAP schema comes from the installed .msg texts (JointTrajectoryControllerState and
    its dependencies); rosbags decodes our CDR with it into the values written."""
    from rclpy.qos import QoSProfile
    from rosbags.highlevel import AnyReader

    from trajectory_server.recording import Recorder, message_definition
    definition = message_definition(control.JointTrajectoryControllerState)
    assert definition.startswith(
        (control_msgs_share() / "msg" / "JointTrajectoryControllerState.msg").read_text())
    for dependency in ("std_msgs/Header", "trajectory_msgs/JointTrajectoryPoint",
                       "trajectory_msgs/MultiDOFJointTrajectoryPoint", "geometry_msgs/Transform"):
        assert f"\nMSG: {dependency}\n" in definition
    state = controller_state()
    with Recorder(tmp_path / "state.mcap", {"robot": "test"}) as recorder:
        recorder.add_topic("/ts/controller_state", control.JointTrajectoryControllerState,
                           QoSProfile(depth=10))
        recorder.write("/ts/controller_state", state, 1_000, 1_000)
    with AnyReader([tmp_path / "state.mcap"]) as reader:
        read = [reader.deserialize(raw, connection.msgtype)
                for connection, _, raw in reader.messages()]
    assert [as_data(msg) for msg in read] == [as_data(state)]


PEER = textwrap.dedent("""
    import sys, time
    import rclpy
    from rclpy.action import ActionServer, CancelResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from trajectory_server.control import FollowJointTrajectory, QueryTrajectoryState

    def execute(handle):
        request = handle.request
        first, last = request.trajectory.points[0], request.trajectory.points[-1]
        feedback = FollowJointTrajectory.Feedback(
            joint_names=request.trajectory.joint_names, desired=last, actual=first,
            multi_dof_joint_names=request.multi_dof_trajectory.joint_names,
            multi_dof_desired=request.multi_dof_trajectory.points[0])
        feedback.error.positions = [b - a for a, b in zip(first.positions, last.positions)]
        for _ in range(600):  # until the client, having had feedback, cancels (60 s at most)
            if handle.is_cancel_requested:
                handle.canceled()
                break
            handle.publish_feedback(feedback)
            time.sleep(0.1)
        else:
            handle.abort()
        echo = ([(t.name, t.position, t.velocity, t.acceleration) for t in request.path_tolerance],
                [(t.joint_name, t.component, t.velocity) for t in request.component_goal_tolerance],
                (request.goal_time_tolerance.sec, request.goal_time_tolerance.nanosec))
        return FollowJointTrajectory.Result(error_code=len(request.trajectory.points),
                                            error_string=repr(echo))

    def query(request, response):
        response.success, response.message = True, "sampled"
        response.name = ["joint_a", "joint_b"]
        seconds = request.time.sec + request.time.nanosec * 1e-9
        response.position, response.velocity = [seconds, 2 * seconds], [1.0, 2.0]
        return response

    rclpy.init()
    node = rclpy.create_node("control_interfaces_peer")
    group = ReentrantCallbackGroup()
    server = ActionServer(node, FollowJointTrajectory, sys.argv[1] + "/follow_joint_trajectory",
                          execute, cancel_callback=lambda _: CancelResponse.ACCEPT,
                          callback_group=group)
    service = node.create_service(QueryTrajectoryState, sys.argv[1] + "/query_state", query,
                                  callback_group=group)
    executor = MultiThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
""")


def exchange(rclpy, node, name):
    """Client side: a goal, feedback, a cancel and the result; then one query. Returns what
    arrived (None for what did not within a minute)."""
    from builtin_interfaces.msg import Time
    from rclpy.action import ActionClient

    def wait(future):
        rclpy.spin_until_future_complete(node, future, timeout_sec=60)
        return future.result() if future.done() else None

    arrived = {"feedback": []}
    client = ActionClient(node, control.FollowJointTrajectory, f"{name}/follow_joint_trajectory")
    if not client.wait_for_server(timeout_sec=60):
        return arrived
    handle = wait(client.send_goal_async(
        goal(), feedback_callback=lambda msg: arrived["feedback"].append(msg.feedback)))
    if handle is None or not handle.accepted:
        return arrived
    deadline = time.monotonic() + 60
    while not arrived["feedback"] and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    wait(handle.cancel_goal_async())
    arrived["result"] = wait(handle.get_result_async())
    query = node.create_client(control.QueryTrajectoryState, f"{name}/query_state")
    if query.wait_for_service(timeout_sec=60):
        request = control.QueryTrajectoryState.Request(time=Time(sec=2, nanosec=250_000_000))
        arrived["response"] = wait(query.call_async(request))
    return arrived


@needs_control
def test_action_and_service_work_between_processes(ros):
    from action_msgs.msg import GoalStatus
    name = f"/control_peer_{os.getpid()}"
    peer = subprocess.Popen([sys.executable, "-c", PEER, name], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    node = ros.create_node(f"control_client_{os.getpid()}")
    try:
        arrived = exchange(ros, node, name)
    finally:
        node.destroy_node()
        output = stop_server(peer)
    sent = goal()
    assert arrived["feedback"], output
    feedback = arrived["feedback"][0]
    assert as_data(feedback.desired) == as_data(sent.trajectory.points[-1])
    assert as_data(feedback.actual) == as_data(sent.trajectory.points[0])
    assert list(feedback.error.positions) == pytest.approx([0.8, -0.8])
    assert as_data(feedback.multi_dof_desired) == as_data(sent.multi_dof_trajectory.points[0])
    assert list(feedback.joint_names) == ["joint_a", "joint_b"]
    result = arrived.get("result")
    assert result is not None, output
    assert result.status == GoalStatus.STATUS_CANCELED
    assert result.result.error_code == 3
    assert ast.literal_eval(result.result.error_string) == (
        [("joint_a", 0.05, -1.0, 0.0), ("joint_b", 0.0, 0.0, 2.5)],
        [("base", control.JointComponentTolerance.Z_AXIS, 0.2)], (0, 500_000_000))
    response = arrived.get("response")
    assert response is not None, output
    assert (response.success, response.message, list(response.name)) == \
        (True, "sampled", ["joint_a", "joint_b"])
    assert list(response.position) == pytest.approx([2.25, 4.5])


def test_wheel_include_folders_are_patched_to_this_pythons(tmp_path):
    """run.py's patch of the wheels' CMake files: both build-machine folders replaced, any
    cp3XX tag, other text kept, a second run a no-op."""
    sys.path.insert(0, str(ROOT))
    try:
        import run
    finally:
        sys.path.remove(str(ROOT))
    exported = tmp_path / "share" / "std_msgs" / "cmake" / "export_std_msgsExport.cmake"
    exported.parent.mkdir(parents=True)
    exported.write_text(
        'INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp312-cp312/include/python3.12;'
        '/opt/python/cp312-cp312/lib/python3.12/site-packages/numpy/_core/include"\n')
    untouched = tmp_path / "share" / "rcl" / "cmake" / "rclConfig.cmake"
    untouched.parent.mkdir(parents=True)
    untouched.write_text('set(rcl_DIR "/opt/python/elsewhere")\n')
    assert run.patch_wheel_include_dirs(tmp_path / "share", "/usr/include/python3.12",
                                        "/venv/numpy/_core/include") == 1
    assert exported.read_text() == ('INTERFACE_INCLUDE_DIRECTORIES "/usr/include/python3.12;'
                                    '/venv/numpy/_core/include"\n')
    assert untouched.read_text() == 'set(rcl_DIR "/opt/python/elsewhere")\n'
    assert run.patch_wheel_include_dirs(tmp_path / "share", "/x", "/y") == 0
