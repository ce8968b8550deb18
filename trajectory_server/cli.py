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
    send.add_argument("--server", default="/trajectory_server",
                      help="the node's fully qualified name (default /trajectory_server)")
    send.add_argument("--timeout", type=float, default=120.0,
                      help="seconds to wait for the final status (default 120)")
    args = parser.parse_args(argv)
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


def _goal_from_arguments(parser, args):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from .messages import message_from_yaml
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
        ns = round(t * 1e9)
        goal.points.append(JointTrajectoryPoint(positions=positions, time_from_start=Duration(
            sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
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
