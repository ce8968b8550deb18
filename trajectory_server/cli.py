"""The `trajectory_server` command."""

import argparse
import sys


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] == "--ros-args":
        from .node import main as run_node
        return run_node(["trajectory_server", *argv])
    parser = argparse.ArgumentParser(
        prog="trajectory_server",
        description="Smooth, limit-respecting joint trajectories (radians, seconds). With no "
                    "command (or with --ros-args ...) it runs the node.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    demo = commands.add_parser("demo", help="the main job: run the node with the panda, a "
                               "follower and a sequence of goals; print a table, plot the run")
    demo.add_argument("--out", default="runs", help="folder for the PNG plot (default: runs)")
    demo.add_argument("--rate", type=float, default=100.0, help="rate_hz of the node (100)")
    lecture = commands.add_parser("lecture", help="plan the lecture's worked examples, print "
                                  "them as tables and plot them (no ROS)")
    lecture.add_argument("--out", default="runs", help="folder for the PNG plots (default: runs)")
    send = commands.add_parser(
        "send", help="publish a joint goal to a running node, wait for its final status",
        description="Publish a trajectory_msgs/JointTrajectory goal with a unique client_tag, "
                    "print the statuses about it, exit 0 if it succeeded (1 otherwise, 2 if no "
                    "answer). Positions in radians, times in seconds from the start.")
    send.add_argument("--joints", help="comma-separated joint names")
    send.add_argument("--positions", help='points separated by ";", values by ",": "0.1,0.2; '
                                          '0.3,0.4"')
    send.add_argument("--times", help="time_from_start of each point, seconds; omitted: the "
                                      "timing comes from the limits")
    send.add_argument("--yaml", help="the whole goal as ros2 topic pub takes it: "
                                     "\"{joint_names: [...], points: [...]}\"")
    send.add_argument("--pose", metavar="x,y,z,qx,qy,qz,qw",
                      help="a Cartesian goal instead: the tip frame to this pose (metres, unit "
                           "quaternion) on a straight line")
    send.add_argument("--frame", default="",
                      help="with --pose: the frame the pose is in (default: the model's root)")
    send.add_argument("--time", type=float, default=0.0,
                      help="with --pose: seconds to reach it (default: from the limits)")
    send.add_argument("--server", default="/trajectory_server",
                      help="the node's fully qualified name (default /trajectory_server)")
    send.add_argument("--timeout", type=float, default=120.0,
                      help="seconds to wait for the final status (default 120)")
    check = commands.add_parser("check", help="verify a recorded run offline (exit 0 PASS, 1 "
                                "violation, 2 unreadable); see check --help", add_help=False)
    check.add_argument("arguments", nargs=argparse.REMAINDER)
    replay = commands.add_parser("replay", help="republish a recording onto its topics with its "
                                 "timing, like ros2 bag play")
    replay.add_argument("recording")
    replay.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    replay.add_argument("--topics", help="comma-separated topics (or suffixes) to replay")
    replay.add_argument("--loop", action="store_true", help="start over at the end")
    plot = commands.add_parser("plot", help="plot a recording, or compare the interpolators "
                               "on one goal")
    plot.add_argument("recording", nargs="?", help="RUN.mcap")
    plot.add_argument("-o", "--output", required=True, help="PNG file to write")
    plot.add_argument("--compare", metavar="GOAL.yaml",
                      help="a JointTrajectory goal (the YAML ros2 topic pub takes; its first "
                           "point is the start): plan it with every interpolator side by side")
    plot.add_argument("--robot", default="panda",
                      help="whose joint limits --compare uses (default panda)")
    commands.add_parser("sim-robot", help="a simulated controller: follows a node's setpoints "
                        "with a lag and publishes /joint_states; see sim-robot --help",
                        add_help=False).add_argument("arguments", nargs=argparse.REMAINDER)
    args, extra = parser.parse_known_args(argv)
    if args.command == "sim-robot":
        from .sim_robot import main as sim_robot_main
        return sim_robot_main(argv[1:])
    if extra and args.command != "check":
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if args.command == "check":
        from .check import main as check_main
        return check_main(argv[1:])
    if args.command == "replay":
        return _replay(args)
    if args.command == "plot":
        return _plot(parser, args)
    if args.command == "demo":
        from .demo import run
        return run(args.out, args.rate)
    if args.command == "lecture":
        from .lecture import report
        report(args.out)
        return 0
    if args.command == "send":
        return _send(parser, args)
    parser.print_help()
    return 2


def _replay(args):
    import rclpy

    from .recording import RecordingError
    from .replay import replay
    rclpy.init()
    node = rclpy.create_node("trajectory_server_replay")
    try:
        count = replay(node, args.recording, rate=args.rate, loop=args.loop,
                       topics=args.topics.split(",") if args.topics else None)
        print(f"replayed {count} messages from {args.recording}")
        return 0
    except (RecordingError, OSError) as error:
        print(f"trajectory_server replay: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _plot(parser, args):
    from .plotting import plot_comparison, plot_recording
    if args.compare:
        import numpy as np
        from trajectory_msgs.msg import JointTrajectory

        from .messages import message_from_yaml
        from .robot import load_robot
        try:
            with open(args.compare) as f:
                goal = message_from_yaml(JointTrajectory, f.read())
        except (OSError, ValueError) as error:
            parser.error(f"plot --compare: {error}")
        robot = load_robot(args.robot)
        index = [robot.joint_names.index(n) for n in goal.joint_names]
        positions = np.array([p.positions for p in goal.points])
        times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                          for p in goal.points])
        plot_comparison(positions, times if np.any(times) else None, args.output,
                        robot.max_velocity[index], robot.max_acceleration[index],
                        list(goal.joint_names), max_jerk=robot.max_jerk[index])
    elif args.recording:
        from .recording import RecordingError, read_recording
        try:
            plot_recording(read_recording(args.recording), args.output)
        except (RecordingError, OSError, ValueError) as error:
            print(f"trajectory_server plot: {error}", file=sys.stderr)
            return 2
    else:
        parser.error("plot: give RUN.mcap or --compare GOAL.yaml")
    print(f"wrote {args.output}")
    return 0


def _goal_from_arguments(parser, args):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from .messages import duration_message, message_from_yaml
    if args.pose is not None:
        return _pose_goal(parser, args)
    if args.yaml is not None:
        if args.joints or args.positions or args.times:
            parser.error("send: give either --yaml or --joints/--positions/--times")
        try:
            return message_from_yaml(JointTrajectory, args.yaml)
        except ValueError as error:
            parser.error(f"send --yaml: {error}")
    if not args.joints or not args.positions:
        parser.error("send: needs --joints and --positions (or --yaml)")
    try:
        points = [[float(v) for v in row.split(",")] for row in args.positions.split(";")]
        times = [float(v) for v in args.times.split(",")] if args.times else [0.0] * len(points)
    except ValueError as error:
        parser.error(f"send: {error}")
    if len(times) != len(points):
        parser.error(f"send: {len(points)} points but {len(times)} times")
    goal = JointTrajectory(joint_names=[n.strip() for n in args.joints.split(",")])
    for positions, t in zip(points, times):
        goal.points.append(JointTrajectoryPoint(positions=positions,
                                                time_from_start=duration_message(t)))
    return goal


def _pose_goal(parser, args):
    from geometry_msgs.msg import Quaternion, Transform, Vector3
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    from .messages import duration_message
    if args.joints or args.positions or args.times or args.yaml:
        parser.error("send: --pose goes without --joints/--positions/--times/--yaml")
    try:
        x, y, z, qx, qy, qz, qw = (float(v) for v in args.pose.split(","))
    except ValueError:
        parser.error(f"send --pose: expected 7 numbers x,y,z,qx,qy,qz,qw, got {args.pose!r}")
    goal = MultiDOFJointTrajectory()
    goal.header.frame_id = args.frame
    goal.points = [MultiDOFJointTrajectoryPoint(
        transforms=[Transform(translation=Vector3(x=x, y=y, z=z),
                              rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))],
        time_from_start=duration_message(args.time))]
    return goal


def _send(parser, args):
    goal = _goal_from_arguments(parser, args)
    import rclpy

    from .client import GoalClient
    rclpy.init()
    node = rclpy.create_node("trajectory_server_send")
    try:
        client = GoalClient(node, args.server)
        if not client.wait_for_server(timeout=10.0):
            print(f"no trajectory_server at {args.server} (is it running, on this "
                  f"ROS_DOMAIN_ID?)", file=sys.stderr)
            return 2
        tag, final = client.send(goal, args.timeout)
        for status in client.events(tag):
            extra = ", ".join(f"{k}={v}" for k, v in status.items()
                              if k not in ("event", "message", "level", "client_tag") and v)
            print(f"{status['event']}: {status['message']}" + (f" [{extra}]" if extra else ""))
        if final is None:
            print(f"no final status within {args.timeout:g} s", file=sys.stderr)
            return 2
        return 0 if final["event"] == "succeeded" else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
