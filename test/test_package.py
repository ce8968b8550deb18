"""The package is an ament_python package that colcon builds, and its executable starts."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from conftest import Harness, stop_server

ROOT = Path(__file__).resolve().parents[1]


def test_package_xml_is_format_3_and_declares_runtime_dependencies():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "trajectory_server"
    assert root.find("export/build_type").text == "ament_python"
    depends = {e.text for e in root.iter("exec_depend")}
    assert {"rclpy", "sensor_msgs", "trajectory_msgs", "control_msgs", "python3-numpy",
            "python3-scipy"} <= depends
    assert (ROOT / "resource" / "trajectory_server").exists()


def test_colcon_builds_the_package_and_the_executable_starts(tmp_path, ros):
    colcon = Path(sys.executable).with_name("colcon")
    workspace = tmp_path / "ws"
    source = workspace / "src" / "trajectory_server"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".venv", ".git", "runs", "build", "install", "log", "__pycache__", "*.egg-info"))
    build = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=workspace,
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    # Our control_msgs definitions (for pip venvs) stay out, even where colcon is pointed at
    # them (COLCON_IGNORE): a ROS install's control_msgs wins.
    for base, found in (("src", ["trajectory_server"]), ("src/trajectory_server/interfaces", [])):
        listed = subprocess.run([str(colcon), "list", "--names-only", "--base-paths", base],
                                cwd=workspace, capture_output=True, text=True, timeout=120,
                                check=False)
        assert listed.stdout.split() == found, listed.stdout + listed.stderr
    assert not (workspace / "install" / "control_msgs").exists()
    install = workspace / "install" / "trajectory_server"
    executable = install / "lib" / "trajectory_server" / "trajectory_server"
    assert executable.exists()
    assert (install / "share" / "trajectory_server" / "package.xml").exists()
    assert (install / "share" / "ament_index" / "resource_index" / "packages"
            / "trajectory_server").exists()
    site = next(install.glob("lib/python3*/site-packages"))
    assert not list(install.rglob("control_msgs*")), "interfaces/ must not be installed"
    env = dict(os.environ, PYTHONPATH=str(site))
    started = subprocess.run([sys.executable, str(executable), "--help"], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=120)
    assert started.returncode == 0, started.stderr
    assert "demo" in started.stdout
    # It runs the built copy, not the source tree.
    where = subprocess.run([sys.executable, "-c", "import trajectory_server; "
                            "print(trajectory_server.__file__)"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=120)
    assert str(install) in where.stdout or str(workspace / "build") in where.stdout
    # The built node runs and streams (as `ros2 run trajectory_server trajectory_server` would).
    node = subprocess.Popen([sys.executable, str(executable), "--ros-args", "-r",
                             "__node:=colcon_built"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    harness = Harness(ros, "/colcon_built")
    try:
        harness.wait_ready()
    finally:
        harness.destroy()
        output = stop_server(node)
    assert "streaming 7 joints of panda" in output
