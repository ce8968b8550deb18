"""control_msgs for the node: the system's on a ROS install, else the subset run.py builds into
the pip venv (interfaces/control_msgs). The one module that imports control_msgs.

FollowJointTrajectory, JointTolerance, JointComponentTolerance, JointTrajectoryControllerState and
QueryTrajectoryState are the interface classes, or None when they cannot be used; MISSING is then
one line saying why and what to install, else None. Importing control_msgs is not enough: its
compiled type support must load too (rclpy needs it for an action server or a publisher), so it
is loaded here, once.
"""

INSTALL = ("on a ROS install: apt-get install ros-jazzy-control-msgs; with the pip venv: "
           "apt-get install build-essential python3-dev, then python3 run.py again")


def _load():
    """(the five classes, None) or ((None,) * 5, why not)."""
    try:
        from control_msgs.action import FollowJointTrajectory
        from control_msgs.msg import (
            JointComponentTolerance,
            JointTolerance,
            JointTrajectoryControllerState,
        )
        from control_msgs.srv import QueryTrajectoryState
        from rclpy.type_support import check_for_type_support

        interfaces = (FollowJointTrajectory, JointTolerance, JointComponentTolerance,
                      JointTrajectoryControllerState, QueryTrajectoryState)
        for interface in interfaces:
            check_for_type_support(interface)
    # Whatever stops it (not installed, a type support library that does not load, an older
    # control_msgs without one of the types) means the same: serve without it, and say why.
    except Exception as error:  # noqa: BLE001
        reason = f"{type(error).__name__}: {error}".strip().replace("\n", " ")
        return (None,) * 5, f"control_msgs cannot be used ({reason}); {INSTALL}"
    return interfaces, None


((FollowJointTrajectory, JointTolerance, JointComponentTolerance, JointTrajectoryControllerState,
  QueryTrajectoryState), MISSING) = _load()
