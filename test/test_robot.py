"""trajectory_server.robot: the example-robot-data arms and URDF paths load with the right joints,
limits, home poses and tip frames (checked against the URDF text and the kinematics)."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio
import pytest

from trajectory_server.robot import ROBOT_NAMES, load_robot, robot_urdf_directory

PANDA_URDF = "panda_description/urdf/panda.urdf"

TWO_JOINT_URDF = """<?xml version="1.0"?>
<robot name="two_joint">
  <link name="base"/> <link name="upper_arm"/> <link name="forearm"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/> <child link="upper_arm"/> <axis xyz="0 0 1"/>
    <limit lower="0.5" upper="1.5" velocity="1.25" effort="10"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper_arm"/> <child link="forearm"/> <origin xyz="0.3 0 0"/> <axis xyz="0 0 1"/>
    <limit velocity="2.5" effort="10"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in ROBOT_NAMES}


def tip_placement_and_jacobian(robot, positions):
    """World placement of the tip frame and its 6 x J Jacobian over the arm joints."""
    model = robot.model
    data = model.createData()
    q = robot.configuration(positions)
    pinocchio.computeJointJacobians(model, data, q)
    pinocchio.updateFramePlacements(model, data)
    frame = model.getFrameId(robot.tip_frame)
    jacobian = pinocchio.getFrameJacobian(model, data, frame, pinocchio.LOCAL_WORLD_ALIGNED)
    columns = [model.joints[model.getJointId(name)].idx_v for name in robot.joint_names]
    return data.oMf[frame], jacobian[:, columns]


def test_robot_names_are_the_six_arms():
    assert ROBOT_NAMES == ("panda", "ur5", "ur10", "kinova", "xarm7", "z1")


def test_panda_has_exactly_the_seven_arm_joints_and_the_tcp_tip(robots):
    panda = robots["panda"]
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.model.nq == 9  # the two finger joints stay in the full model
    assert panda.tip_frame == "panda_hand_tcp"
    np.testing.assert_array_equal(panda.max_acceleration, [15, 7.5, 10, 12.5, 15, 20, 20])


def test_panda_limits_equal_the_urdf_text(robots):
    panda = robots["panda"]
    root = ET.parse(robot_urdf_directory() / PANDA_URDF).getroot()
    limits = {joint.get("name"): joint.find("limit") for joint in root.iter("joint")}
    for j, name in enumerate(panda.joint_names):
        assert panda.max_velocity[j] == float(limits[name].get("velocity"))
        assert panda.lower[j] == float(limits[name].get("lower"))
        assert panda.upper[j] == float(limits[name].get("upper"))


def test_panda_zero_violates_joint_4_but_home_is_inside(robots):
    panda = robots["panda"]
    assert panda.upper[3] < 0  # joint 4 never reaches 0
    np.testing.assert_allclose(panda.home, [0, -math.pi / 4, 0, -3 * math.pi / 4, 0,
                                            math.pi / 2, math.pi / 4])
    assert np.all(panda.lower < panda.home) and np.all(panda.home < panda.upper)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_every_robot_loads_with_home_strictly_inside_and_positive_limits(robots, name):
    robot = robots[name]
    count = len(robot.joint_names)
    assert robot.name == name and count >= 6
    assert not any("finger" in j.lower() or "gripper" in j.lower() for j in robot.joint_names)
    for array in (robot.lower, robot.upper, robot.max_velocity, robot.max_acceleration, robot.home):
        assert array.shape == (count,)
    assert np.all(robot.lower < robot.home) and np.all(robot.home < robot.upper)
    assert np.all(robot.max_velocity > 0) and np.all(np.isfinite(robot.max_velocity))
    assert np.all(robot.max_acceleration > 0)
    assert robot.model.existFrame(robot.tip_frame)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_every_home_is_away_from_a_singularity(robots, name):
    robot = robots[name]
    placement, jacobian = tip_placement_and_jacobian(robot, robot.home)
    assert np.all(np.isfinite(placement.translation))
    assert np.linalg.svd(jacobian, compute_uv=False).min() > 0.05  # metres (or m/rad)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_configuration_and_arm_positions_round_trip(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(7)
    low = np.maximum(robot.lower, -math.pi + 1e-6)  # continuous joints come back in (-pi, pi]
    high = np.minimum(robot.upper, math.pi - 1e-6)
    for _ in range(5):
        positions = rng.uniform(low, high)
        q = robot.configuration(positions)
        assert q.shape == (robot.model.nq,)
        np.testing.assert_allclose(robot.arm_positions(q), positions, atol=1e-12)
        np.testing.assert_allclose(robot.configuration(robot.arm_positions(q)), q, atol=1e-12)


def test_kinova_continuous_joints_have_no_limits_and_use_cos_sin(robots):
    kinova = robots["kinova"]
    model = kinova.model
    continuous = [name for name in kinova.joint_names
                  if model.joints[model.getJointId(name)].nq == 2]
    assert continuous == ["j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"]
    positions = kinova.home.copy()
    positions[0] = 2.0
    q = kinova.configuration(positions)
    start = model.joints[model.getJointId("j2s6s200_joint_1")].idx_q
    np.testing.assert_allclose(q[start:start + 2], [math.cos(2.0), math.sin(2.0)])
    assert np.isneginf(kinova.lower[0]) and np.isposinf(kinova.upper[0])
    # One full turn of a continuous joint is the same configuration.
    positions[0] += 2 * math.pi
    np.testing.assert_allclose(kinova.configuration(positions), q, atol=1e-12)


def test_panda_fingers_sit_mid_range(robots):
    panda = robots["panda"]
    q = panda.configuration(panda.home)
    np.testing.assert_allclose(q[7:], [0.02, 0.02])  # finger limits are [0, 0.04] m


def test_panda_home_puts_the_tip_in_front_of_the_robot(robots):
    placement, _ = tip_placement_and_jacobian(robots["panda"], robots["panda"].home)
    x, y, z = placement.translation
    assert np.all(np.isfinite([x, y, z]))
    assert x > 0.2 and abs(y) < 1e-9 and 0.2 < z < 1.0  # metres


def test_arrays_are_read_only(robots):
    with pytest.raises(ValueError):
        robots["panda"].home[0] = 1.0


def test_a_urdf_path_loads_with_the_default_rules(tmp_path):
    path = tmp_path / "two_joint.urdf"
    path.write_text(TWO_JOINT_URDF)
    robot = load_robot(str(path))
    assert robot.name == "two_joint" and robot.urdf_path == str(path)
    assert robot.joint_names == ("shoulder", "elbow")
    np.testing.assert_array_equal(robot.lower, [0.5, -np.inf])
    np.testing.assert_array_equal(robot.upper, [1.5, np.inf])
    np.testing.assert_array_equal(robot.max_velocity, [1.25, 2.5])
    np.testing.assert_array_equal(robot.max_acceleration, [5.0, 5.0])
    np.testing.assert_array_equal(robot.home, [1.0, 0.0])  # 0 is outside [0.5, 1.5]: the middle
    assert robot.tip_frame == "forearm"
    assert robot.model.nq == 3  # the continuous elbow takes (cos, sin)


def test_an_unknown_name_raises_and_lists_the_valid_names():
    with pytest.raises(ValueError, match="pr2") as error:
        load_robot("pr2")
    assert all(name in str(error.value) for name in ROBOT_NAMES)


def test_a_missing_file_raises_naming_it(tmp_path):
    missing = tmp_path / "missing.urdf"
    with pytest.raises(ValueError, match="missing.urdf"):
        load_robot(str(missing))


def test_an_unparsable_file_raises_naming_it(tmp_path):
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='broken'><link")
    with pytest.raises(ValueError, match="broken.urdf"):
        load_robot(str(broken))
