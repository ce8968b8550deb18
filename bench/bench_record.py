"""Benchmark of recording: two nodes streaming at 1000 Hz at the same time, one recording and one
not (the stalls of a shared VM hit both alike, so the difference is the recording's), the bytes
per setpoint, and how long `check` takes on a synthetic 1-hour recording.

    .venv/bin/python bench/bench_record.py [--seconds 10] [--rounds 3] [--hours 1] [--check-only]

Targets (issue 5): missed ticks and period error with recording on <= 1.1x of off; check under
10 s per hour of 1 kHz setpoints.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_stream import (cpu_seconds, receive, stop,  # noqa: E402
                          stream_statistics)  # (importing it sets the ROS domain too)

import rclpy  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from trajectory_server.check import check  # noqa: E402
from trajectory_server.recording import Recorder, read_recording  # noqa: E402
from trajectory_server.robot import load_robot  # noqa: E402

RATE = 1000.0


def start_node(namespace, record_to=None):
    args = [sys.executable, "-m", "trajectory_server", "--ros-args", "-r", f"__ns:={namespace}",
            "-p", f"rate_hz:={RATE}"]
    if record_to is not None:
        args += ["-p", "record:=true", "-p", f"record_path:={record_to}"]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def paired_round(node, seconds, record_to, order):
    """Two nodes streaming at once, one recording to `record_to` and one not, started in
    `order`: the machine's stalls hit both alike, so their difference is the recording's.
    Per side: stream_statistics, the ticks missing from the stamps received, CPU %."""
    servers = {side: start_node(f"/{side}", record_to if side == "on" else None)
               for side in order}
    topics = {side: f"/{side}/trajectory_server/joint_setpoints" for side in servers}
    start = {}

    def begin():
        start.update(t=time.monotonic(), **{side: cpu_seconds(server.pid)
                                            for side, server in servers.items()})

    try:
        times = receive(node, list(topics.values()), seconds, begin)
        elapsed = time.monotonic() - start["t"]
        results = {}
        for side, server in servers.items():
            stamps = times[topics[side]][:, 2]
            ticks = round((stamps[-1] - stamps[0]) * RATE / 1e9) + 1
            results[side] = dict(stream_statistics(times[topics[side]], RATE),
                                 missed=ticks - len(stamps),
                                 cpu=100 * (cpu_seconds(server.pid) - start[side]) / elapsed)
    finally:
        for server in servers.values():
            stop(server)
    return results


AHEAD = 200_000
"""Setpoints the synthetic hour's producer may be ahead of the recorder's writer process (~30 MB
queued): on a loaded machine the writer falls behind a producer that never waits, and beyond
MAX_BACKLOG the recorder drops (as it must for a node); the hour is there to time check."""


def synthetic_hour(path, hours):
    """A recording of `hours` of 1 kHz setpoints: every joint on a slow sine inside its limits;
    the number of setpoints. The producer waits while it is AHEAD of the writer. Exits if the
    recorder lost any (close waits for the writer)."""
    robot = load_robot("panda")
    names = list(robot.joint_names)
    parameters = {"rate_hz": RATE, "max_velocity": robot.max_velocity.tolist(),
                  "max_acceleration": robot.max_acceleration.tolist(), "velocity_scaling": 1.0,
                  "acceleration_scaling": 1.0, "goal_position_tolerance": 1e-3}
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    count = int(hours * 3600 * RATE)
    epoch = time.time_ns()
    omega = 0.5  # rad/s: amplitude 0.2 rad -> 0.1 rad/s, 0.05 rad/s^2
    msg = JointState(name=names)  # one message, refilled: as the node serializes each once
    with Recorder(path, parameters) as recorder:
        recorder.add_topic("/trajectory_server/joint_setpoints", JointState, qos)
        for first in range(0, count, 10_000):  # the sines of 10,000 ticks at a time
            while first - recorder.written > AHEAD and recorder.error is None:
                time.sleep(0.05)
            t = np.arange(first, min(first + 10_000, count)) / RATE
            positions = (robot.home + 0.2 * np.sin(omega * t)[:, None]).tolist()
            speeds = np.repeat(0.2 * omega * np.cos(omega * t)[:, None], len(names), 1).tolist()
            for k, position, velocity in zip(range(first, count), positions, speeds):
                msg.position, msg.velocity = position, velocity
                stamp = epoch + k * 1_000_000
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
                recorder.write("/trajectory_server/joint_setpoints", serialize_message(msg),
                               stamp, stamp)
    if recorder.error is not None or recorder.lost:
        sys.exit(f"the synthetic recording is incomplete: {recorder.describe()}")
    return count


def time_check(hours):
    """Print how long `check` takes on a synthetic recording of `hours` (its writing not timed),
    in this process and through the command (`trajectory_server check FILE`, start-up
    included). A file that does not hold every setpoint written is a failed run."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "hour.mcap"
        began = time.monotonic()
        count = synthetic_hour(path, hours)
        written = time.monotonic() - began
        os.sync()  # the kernel's writing back of the file belongs to the writing, not to check
        began = time.monotonic()
        command = subprocess.run([sys.executable, "-m", "trajectory_server", "check", str(path)],
                                 stdout=subprocess.PIPE, text=True)
        through_command = time.monotonic() - began
        began = time.monotonic()
        report = check(path)
        took = time.monotonic() - began
        if report.truncated or report.setpoint_count != count or command.returncode:
            sys.exit(f"the synthetic recording holds {report.setpoint_count} of {count} "
                     f"setpoints (truncated: {report.truncated}); check exited "
                     f"{command.returncode}:\n{command.stdout}")
        print(f"check on a synthetic {hours:g} h recording ({count} setpoints, all read back; "
              f"{os.path.getsize(path) / 1e6:.0f} MB, written in {written:.0f} s): "
              f"{through_command:.1f} s through the command ({through_command / hours:.1f} s per "
              f"hour; target < 10), {took:.1f} s in this process; verdict "
              f"{'PASS' if report.passed else 'FAIL'}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--check-only", action="store_true",
                        help="only time check on the synthetic recording (no stream runs)")
    args = parser.parse_args()
    if not args.check_only:
        time_stream(args.seconds, args.rounds)
    time_check(args.hours)


def time_stream(seconds, rounds):
    """Print the paired rounds (recording off and on at the same time), the ratios of the
    totals, and the bytes per setpoint."""
    rclpy.init()
    node = rclpy.create_node("bench_record")
    runs = {"off": [], "on": []}
    print(f"# bench_record: {RATE:g} Hz, {rounds} rounds of {seconds:g} s, each with two nodes "
          f"streaming at once, one recording; {os.cpu_count()} cores")
    print("| round | recording | delivered /s | missed ticks | period error p50 us | p99 us | "
          "max us | CPU % (with its writer process) |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(1, rounds + 1):
            path = Path(tmp) / f"run{n}.mcap"
            results = paired_round(node, seconds, path, ("off", "on") if n % 2 else ("on", "off"))
            for name in runs:
                r = results[name]
                runs[name].append(r)
                print(f"| {n} | {name} | {r['delivered']:.1f} | {r['missed']} | {r['p50']:.1f} |"
                      f" {r['p99']:.0f} | {r['max']:.0f} | {r['cpu']:.0f} |", flush=True)
        recording = read_recording(path)
        setpoints = len(recording.on("/joint_setpoints"))
        size = os.path.getsize(path)

    def total(name, key):
        return sum(r[key] for r in runs[name])

    def median(name, key):
        return float(np.median([r[key] for r in runs[name]]))

    print(f"\nratios on/off over the {rounds} rounds: missed ticks "
          f"{total('on', 'missed') / max(total('off', 'missed'), 1):.2f} ({total('on', 'missed')}"
          f" / {total('off', 'missed')}), period error p50 "
          f"{median('on', 'p50') / median('off', 'p50'):.2f}, p99 "
          f"{median('on', 'p99') / median('off', 'p99'):.2f} (medians of the rounds)")
    print(f"bytes per setpoint: {size / max(setpoints, 1):.1f} ({size} bytes, {setpoints} "
          f"setpoints and {len(recording.messages) - setpoints} other messages)")
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
