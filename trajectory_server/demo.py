"""`trajectory_server demo`: the node with the default panda, a simulated controller that follows
its setpoints with a lag and publishes /joint_states (the node's robot feedback), and a sequence
of goals that shows the interpolators, ending with a FollowJointTrajectory goal sent the way
MoveIt sends one. Prints a table of the run and writes a PNG plot of it. Radians and seconds
(degrees where the lecture's example is quoted)."""

import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .machine_watch import MachineWatch

SERVER = "/trajectory_server"
JOINTS = ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4"]


def _steps(deg):
    return [math.radians(d) for d in deg]


ROBOT_LAG = 0.05
"""s, the simulated controller's time constant: its tracking error shows in the plot."""
MISSED_TICKS_ALLOWED = 0.05
"""The share of ticks the recorded stream may have missed (the node skips and counts them) for
the demo's check to pass, besides those a MachineWatch beside it missed too (the machine's own
stalls: this kind of VM pauses now and then, once for 17 s)."""


def run(out_dir="runs", rate_hz=100.0):
    """Run the demo: goals, a recording, its check and its plot. Returns 0 when every goal ended
    as planned and the check passed."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if "ROS_DOMAIN_ID" not in os.environ:  # keep to ourselves unless told otherwise
        os.environ["ROS_DOMAIN_ID"] = str(random.randint(100, 199))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    print(f"starting the node (panda, {rate_hz:g} Hz, ROS_DOMAIN_ID="
          f"{os.environ['ROS_DOMAIN_ID']})", flush=True)
    recording = out_dir / time.strftime("demo_%Y%m%dT%H%M%SZ.mcap", time.gmtime())
    watch = MachineWatch(rate_hz)
    from .robot import load_robot
    panda = load_robot("panda")
    robot = subprocess.Popen([sys.executable, "-m", "trajectory_server", "sim-robot", "--joints",
                              ",".join(panda.joint_names), "--initial",
                              ",".join(f"{q:.17g}" for q in panda.home), "--lag",
                              str(ROBOT_LAG), "--rate", str(rate_hz)])
    server = subprocess.Popen([sys.executable, "-m", "trajectory_server", "--ros-args", "-p",
                               f"rate_hz:={rate_hz}", "-p", "record:=true", "-p",
                               f"record_path:={recording}", "-p",
                               "joint_states_topic:=/joint_states"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    import rclpy
    rclpy.init()
    try:
        goals_ok = _sequence(rclpy, rate_hz)
    finally:
        rclpy.try_shutdown()
        server.send_signal(signal.SIGINT)  # the node closes the recording complete
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        robot.send_signal(signal.SIGINT)
        robot.wait(timeout=20)
        machine = watch.report()
        watch.close()
    return _verify(recording, out_dir, goals_ok, machine)


def _verify(path, out_dir, goals_ok, machine):
    """Check the recording offline, print the verdict, plot it. `machine`: the MachineWatch's
    report."""
    from .check import check
    from .plotting import plot_recording
    from .recording import read_recording

    recording = read_recording(path)
    ticks = len(recording.on("/joint_setpoints"))
    allowed = int(MISSED_TICKS_ALLOWED * ticks)
    longest = max((end - begin for begin, end in machine["stalls"]), default=0) * 1e-9
    print(f"\na bare tick loop beside the node ({machine['scheduling']}) missed "
          f"{machine['missed']} ticks, the longest stall {longest:.3f} s: the machine's own")
    print(f"recorded {len(recording.messages)} messages to {path}; "
          f"trajectory_server check (allowing {allowed} missed ticks, {MISSED_TICKS_ALLOWED:.0%}, "
          f"besides the machine's):")
    report = check(path, {"max_missed_ticks": allowed, "machine_stalls": machine["stalls"]})
    print(report.format())
    plot = out_dir / "demo_run.png"
    plot_recording(recording, plot)
    print(f"wrote {plot}")
    ok = goals_ok and report.passed
    print("demo:", "every goal ended as planned, and the recording checks clean" if ok else
          "SOMETHING DID NOT END AS PLANNED (see above)")
    return 0 if ok else 1


def _sequence(rclpy, rate_hz):
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from .client import GoalClient
    from .messages import duration_message, stamp_ns

    node = rclpy.create_node("trajectory_server_demo")
    setpoints = []  # the follower: what a controller would receive
    tracking = []   # |measured - setpoint| per joint, when the measured state comes in

    def follow(msg):
        setpoints.append((stamp_ns(msg.header.stamp), list(msg.position),
                          list(msg.velocity)))

    def measured(msg):
        if setpoints and list(msg.name) == names:
            tracking.append(np.abs(np.array(msg.position) - setpoints[-1][1]))

    from .robot import load_robot
    names = list(load_robot("panda").joint_names)
    node.create_subscription(JointState, f"{SERVER}/joint_setpoints", follow,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(JointState, "/joint_states", measured,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    client = GoalClient(node, SERVER)
    if not client.wait_for_server(timeout=60):
        print("the node did not come up", file=sys.stderr)
        return 1
    set_parameters = node.create_client(SetParameters, f"{SERVER}/set_parameters")
    get_parameters = node.create_client(GetParameters, f"{SERVER}/get_parameters")

    def call(service, request):
        service.wait_for_service(timeout_sec=10)
        future = service.call_async(request)
        client.spin_until(future.done, 10)
        return future.result()

    def configure(**values):
        call(set_parameters, SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]))

    def goal(joints, points, times=None):
        msg = JointTrajectory(joint_names=joints)
        for i, positions in enumerate(points):
            msg.points.append(JointTrajectoryPoint(positions=positions, time_from_start=(
                duration_message(times[i] if times else 0.0))))
        return msg

    reply = call(get_parameters, GetParameters.Request(names=["max_velocity", "max_acceleration",
                                                               "velocity_scaling",
                                                               "acceleration_scaling"]))
    v_max, a_max, v_scale, a_scale = (parameter_value_to_python(v) for v in reply.values)
    v_max, a_max = np.array(v_max) * v_scale, np.array(a_max) * a_scale
    client.spin_until(lambda: len(setpoints) > 10, 10)
    home = np.array(setpoints[-1][1])
    print("home:", np.round(home, 4).tolist(), "rad")

    runs = []  # (label, tag)

    def send(label, msg, wait=True):
        tag = client.publish(msg)
        runs.append((label, tag))
        if wait:
            client.final_status(tag, 60)
        return tag

    lecture = _steps([10, 35, 25, 10])
    send("joint 1 to 10° (quintic, timed from the limits)", goal(["panda_joint1"],
                                                                   [[lecture[0]]]))
    configure(interpolator="lspb", blend_acceleration=[math.radians(50)])
    send("lecture LSPB 10°, 35°, 25°, 10° (2, 1, 3 s; |a| = 50°/s²)",
         goal(["panda_joint1"], [[lecture[1]], [lecture[2]], [lecture[3]]], [2.0, 3.0, 6.0]))
    configure(interpolator="quintic", blend_acceleration=0.0)
    pose = (home[:4] + [0.4, 0.3, -0.3, 0.4]).tolist()
    send("4-joint quintic through a via point (1.5, 3 s)",
         goal(JOINTS, [(home[:4] + [0.2, 0.15, -0.15, 0.2]).tolist(), pose], [1.5, 3.0]))
    send("4-joint goal timed from the limits", goal(JOINTS, [(home[:4] - [0.5, 0.2, 0.3, 0.2])
                                                             .tolist()]))
    _cartesian_line(client, configure, setpoints, send)
    first = send("a long goal ...", goal(JOINTS, [(home[:4] + [1.2, 0.5, 0.6, 0.5]).tolist()],
                                         [4.0]), wait=False)
    client.spin_until(lambda: False, 1.5)
    send("... preempted mid-motion by a goal home (all 7 joints)",
         goal([f"panda_joint{k}" for k in range(1, 8)], [home.tolist()], [2.5]))
    client.final_status(first, 5)
    action_ok = _moveit_goal(node, client, setpoints, home)
    client.spin_until(lambda: False, 1.2)  # one more state status

    ok = _report(client, runs, setpoints, v_max, a_max, rate_hz)
    if tracking:
        worst = np.max(tracking, axis=0)
        print(f"tracking error of the simulated controller (lag {ROBOT_LAG:g} s), max per joint "
              f"[rad]: {np.round(worst, 4).tolist()}")
    return ok and action_ok


def _moveit_goal(node, client, setpoints, home):
    """One FollowJointTrajectory goal as MoveIt sends it: positions, velocities and
    accelerations at every point (a time-parametrized quintic of the whole move), the first
    point the current state. Prints its result; True if it succeeded."""
    from rclpy.action import ActionClient
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from . import control
    from .messages import duration_message
    if control.MISSING:
        print(f"\nFollowJointTrajectory: not available here ({control.MISSING})")
        return True
    action = ActionClient(node, control.FollowJointTrajectory,
                          f"{SERVER}/follow_joint_trajectory")
    if not action.wait_for_server(timeout_sec=10):
        print("\nFollowJointTrajectory: the action server did not come up")
        return False
    start = np.array(setpoints[-1][1])
    target = home + np.array([0.3, -0.3, 0.3, 0.3, -0.3, 0.3, 0.3])
    duration, count = 2.0, 30
    goal = control.FollowJointTrajectory.Goal()
    goal.trajectory = JointTrajectory(joint_names=[f"panda_joint{k}" for k in range(1, 8)])
    for t in np.linspace(0.0, duration, count):
        s = t / duration
        shape, rate, curve = (10 * s**3 - 15 * s**4 + 6 * s**5,
                              (30 * s**2 - 60 * s**3 + 30 * s**4) / duration,
                              (60 * s - 180 * s**2 + 120 * s**3) / duration**2)
        goal.trajectory.points.append(JointTrajectoryPoint(
            positions=(start + shape * (target - start)).tolist(),
            velocities=(rate * (target - start)).tolist(),
            accelerations=(curve * (target - start)).tolist(),
            time_from_start=duration_message(t)))
    sent = action.send_goal_async(goal)
    client.spin_until(sent.done, 10)
    handle = sent.result()
    result = handle.get_result_async()
    client.spin_until(result.done, 30)
    if not result.done():
        print("\nFollowJointTrajectory: no result")
        return False
    answer = result.result().result
    print(f"\nFollowJointTrajectory, MoveIt-style ({count} points with p, v, a; the first the "
          f"current state): error_code {answer.error_code} "
          f"({'SUCCESSFUL' if answer.error_code == 0 else answer.error_string})")
    return answer.error_code == 0


def _cartesian_line(client, configure, setpoints, send):
    """The tip 20 cm along x on a straight line, lspb time law (accelerate, cruise, decelerate):
    sent, then measured on the follower's setpoints by forward kinematics."""
    import pinocchio
    from geometry_msgs.msg import Quaternion, Transform, Vector3
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    from .cartesian import tip_pose
    from .robot import load_robot
    panda = load_robot("panda")
    start, quaternion = tip_pose(panda, setpoints[-1][1])
    end = start + [0.2, 0.0, 0.0]
    line = MultiDOFJointTrajectory()
    line.header.frame_id = "panda_link0"
    line.points = [MultiDOFJointTrajectoryPoint(transforms=[Transform(
        translation=Vector3(x=end[0], y=end[1], z=end[2]),
        rotation=Quaternion(x=quaternion[0], y=quaternion[1], z=quaternion[2],
                            w=quaternion[3]))])]
    configure(interpolator="lspb")
    first = len(setpoints)
    send("Cartesian: tip 20 cm along x, straight line (lspb)", line)
    configure(interpolator="quintic")
    rows = setpoints[first:]
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    tip = np.array([tip_pose(panda, r[1])[0] for r in rows])
    along = np.clip((tip - start) @ (end - start) / 0.04, 0, 1)
    off_line = np.linalg.norm(tip - (start + along[:, None] * (end - start)), axis=1).max()
    speed = np.linalg.norm(np.diff(tip, axis=0), axis=1) / (np.diff(stamps) * 1e-9)
    rotation = pinocchio.Quaternion(np.array(quaternion)).toRotationMatrix()
    turn = max(np.linalg.norm(pinocchio.log3(rotation.T @ pinocchio.Quaternion(
        np.array(tip_pose(panda, r[1])[1])).toRotationMatrix())) for r in rows)
    print(f"Cartesian line: tip off the line by at most {off_line * 1e3:.4f} mm, orientation "
          f"by at most {turn * 1e3:.4f} mrad; peak tip speed {speed.max():.4f} m/s "
          f"(max_linear_velocity 0.25 m/s)")


def _report(client, runs, setpoints, v_max, a_max, rate_hz):
    """The follower's view: each goal's outcome, peaks against limits, rate. True if every goal
    ended as planned."""
    print("\ngoal                                                         outcome     "
          "duration [s]  time scale")
    ok = True
    for label, tag in runs:
        events = {s["event"]: s for s in client.events(tag)}
        accepted = events.get("accepted", {})
        final = next((e for e in ("succeeded", "preempted", "rejected", "canceled")
                      if e in events), "no answer")
        expected = "preempted" if label.endswith("...") else "succeeded"
        ok &= final == expected
        print(f"{label:<60} {final:<11} {float(accepted.get('duration', 'nan')):>12.3f}  "
              f"{float(accepted.get('time_scale', 'nan')):>10.4g}")
    stamps = np.array([s[0] for s in setpoints], dtype=np.int64)
    q = np.array([s[1] for s in setpoints])
    qd = np.array([s[2] for s in setpoints])
    t = (stamps - stamps[0]) * 1e-9
    qdd = np.gradient(qd, t, axis=0)
    state = [s for s in client.statuses if s["event"] == "state"]
    missed = state[-1]["missed_ticks"] if state else "?"
    print("\njoint          peak |v| [rad/s]  max_velocity  peak |a| [rad/s²]  max_acceleration")
    for k in range(q.shape[1]):
        print(f"panda_joint{k + 1:<3} {np.abs(qd[:, k]).max():>16.4f}  {v_max[k]:>12.4f}  "
              f"{np.abs(qdd[:, k]).max():>17.4f}  {a_max[k]:>16.4f}")
    span = t[-1]
    print(f"\nsetpoints received: {len(t)} over {span:.2f} s: {(len(t) - 1) / span:.2f} Hz "
          f"(rate_hz {rate_hz:g}); missed ticks (node): {missed}")
    print("the follower got every goal ended as planned" if ok else
          "SOME GOAL DID NOT END AS PLANNED")
    return ok
