"""The `trajectory_server` command."""

import argparse
import sys


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="trajectory_server",
        description="Smooth, limit-respecting joint trajectories (radians, seconds).")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    demo = commands.add_parser("demo", help="the main job: plan the lecture's worked examples, "
                               "print them and plot them")
    demo.add_argument("--out", default="runs", help="folder for the PNG plots (default: runs)")
    args = parser.parse_args(argv)
    if args.command == "demo":
        from .lecture import report
        report(args.out)
        return 0
    parser.print_help()
    return 2


if __name__ == "__main__":
    sys.exit(main())
