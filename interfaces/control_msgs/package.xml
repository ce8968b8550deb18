<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>control_msgs</name>
  <version>5.8.0</version>
  <description>The control_msgs interfaces trajectory_server uses (FollowJointTrajectory,
    JointTolerance, JointComponentTolerance, JointTrajectoryControllerState,
    QueryTrajectoryState), wire-compatible with control_msgs 5.x (Jazzy). Built by
    trajectory_server's run.py into a pip venv only; never with colcon.</description>
  <maintainer email="trajectory-server@example.com">trajectory_server developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
