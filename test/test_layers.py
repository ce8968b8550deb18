"""The layers the README's Layout promises: the numerical core imports numpy, scipy and ruckig,
no ROS and no pinocchio; the ROS-free tools (parameters, errors) likewise."""

import subprocess
import sys

import pytest

CORE = ["interpolation", "plan_input", "plan_durations", "plan_fit", "plan_candidates",
        "trajectory", "polynomial", "lspb", "jerk", "motion", "stream", "errors", "limits",
        "bounds", "parameters"]
FORBIDDEN = ("rclpy", "rosidl", "rcl_interfaces", "builtin_interfaces", "pinocchio", "eigenpy",
             "mcap", "matplotlib")


@pytest.mark.parametrize("module", CORE)
def test_the_core_imports_no_ros_and_no_pinocchio(module):
    code = (f"import sys, trajectory_server.{module}\n"
            f"print(sorted({{m.split('.')[0] for m in sys.modules}}))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    loaded = set(eval(result.stdout))
    assert not loaded & set(FORBIDDEN), sorted(loaded & set(FORBIDDEN))
    assert "trajectory_server" in loaded  # the pattern sees what is imported
