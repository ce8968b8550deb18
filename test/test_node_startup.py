"""Start-up: parameter types, robots, namespaces and remaps, bad start-up values, and the send
command, each against a node in its own process."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import Harness, start_server, stop_server

from trajectory_server.robot import load_robot


def run_node(ros, server="/trajectory_server", **parameters):
    process = start_server(**parameters)
    harness = Harness(ros, server)
    return process, harness


@pytest.mark.parametrize("rate", ["100", "100.0", "1000"])
def test_rate_as_integer_or_double_and_1khz(ros, rate):
    process, h = run_node(ros, rate_hz=rate)
    try:
        h.wait_ready()
        h.spin(1.0)
        stamps = np.array([s[0] for s in h.setpoints[-200:]], dtype=np.int64)
        steps = np.diff(stamps)
        assert np.min(steps) == round(1e9 / float(rate))  # consecutive ticks one period apart
        assert np.all(steps % round(1e9 / float(rate)) == 0)
        assert h.get_parameters("rate_hz")[0] == float(rate)
    finally:
        h.destroy()
        stop_server(process)


def test_another_robot_in_a_namespace_with_a_remapped_name(ros):
    process = subprocess.Popen([sys.executable, "-m", "trajectory_server", "--ros-args", "-r",
                                "__ns:=/cell", "-r", "__node:=arm", "-p", "robot:=ur5"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    h = Harness(ros, "/cell/arm")
    try:
        h.wait_ready()
        ur5 = load_robot("ur5")
        assert h.joint_names == list(ur5.joint_names)
        np.testing.assert_allclose(h.last_state()[0], ur5.home)
        v_max, a_max = h.get_parameters("max_velocity", "max_acceleration")
        np.testing.assert_allclose(v_max, ur5.max_velocity)  # effective values, not empty
        np.testing.assert_allclose(a_max, ur5.max_acceleration)
        tag, final = h.send(h.goal(["elbow_joint"], [[1.2]]))
        assert final["event"] == "succeeded"
    finally:
        h.destroy()
        stop_server(process)


@pytest.mark.parametrize("parameter, value, words", [
    ("velocity_scaling", "2.0", "velocity_scaling"),
    ("robot", "r2d2", "r2d2"),
    ("joint_names", "[panda_joint1,elbow]", "elbow"),
    ("initial_positions", "[0.0,0.0,0.0,0.0,0.0,0.0,0.0]", "panda_joint4"),
    ("max_velocity", "[1.0,2.0]", "max_velocity"),
    ("thread_priority", "100", "0..99"),
    ("thread_priority", "2.5", "0..99"),
    ("blend_acceleration", "[1.0,2.0]", "2 values"),
    ("max_velocity", "[20.0,2.0,2.0,2.0,2.0,2.0,2.0]", "2.175"),  # above the URDF's
    ("max_acceleration", "[500.0,5.0,5.0,5.0,5.0,5.0,5.0]", "15"),  # above the datasheet's
    ("max_velocity", "[1.0e-300,1.0,1.0,1.0,1.0,1.0,1.0]", "floor"),
    ("velocity_scaling", ".nan", "nan"),
    ("rate_hz", "abc", "rate_hz"),
    ("interpolator", "5", "interpolator"),
    ("max_velcity", "[1.0]", "not a parameter"),  # a typo is not ignored
    ("use_sim_time", "true", "sim time"),
    ("use_sim_time", "1", "BOOL"),  # rclpy's own type error
    ("record_path", "", "record_path"),  # a -p rule rcl cannot parse
    ("max_velocity", "[1.0,abc]", "max_velocity"),  # the same
])
def test_bad_start_up_values_stop_the_node_with_one_line(parameter, value, words):
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "--ros-args", "-p",
                             f"{parameter}:={value}"], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    ours = [line for line in lines if line.startswith("trajectory_server:")]
    assert len(ours) == 1 and parameter in ours[0] and words in ours[0], result.stderr
    assert all("[rcl]" in line for line in lines if line not in ours), result.stderr  # its own
    assert "Traceback" not in result.stdout + result.stderr


def test_send_command_waits_for_the_final_status(ros, server):
    h = Harness(ros)
    try:
        h.wait_ready()
    finally:
        h.destroy()
    ok = subprocess.run([sys.executable, "-m", "trajectory_server", "send", "--joints",
                         "panda_joint1,panda_joint2", "--positions", "0.2,-0.6; 0.1,-0.7",
                         "--times", "0.5,1"], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "accepted" in ok.stdout and "succeeded" in ok.stdout
    yaml_goal = ("{joint_names: [panda_joint1], points: [{positions: [0.0], "
                 "time_from_start: {sec: 1}}]}")
    ok = subprocess.run([sys.executable, "-m", "trajectory_server", "send", "--yaml", yaml_goal],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    bad = subprocess.run([sys.executable, "-m", "trajectory_server", "send", "--joints",
                          "panda_joint1", "--positions", "9.0"], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 1
    assert "rejected" in bad.stdout and "position_limit" in bad.stdout
