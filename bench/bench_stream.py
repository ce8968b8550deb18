"""Benchmark of the setpoint stream: the node at 100, 500 and 1000 Hz for 10 s each, with this
process as the subscriber, against a plain rclpy timer node publishing the same message; and the
latency from publishing a goal to receiving the first setpoint of its plan.

    .venv/bin/python bench/bench_stream.py [--seconds 10] [--rates 100,500,1000]

Targets (issue 3): at 1000 Hz, delivered setpoints/s well above the plain timer (aim >= 990)
and a median period error <= 50 us; latency <= one period + 1 ms.
"""

import argparse
import glob
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np

os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(100, 199)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from builtin_interfaces.msg import Duration  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from trajectory_server.machine_watch import MachineWatch  # noqa: E402
from trajectory_server.messages import key_values, stamp_ns  # noqa: E402

PLAIN_TIMER = """
import sys, rclpy
from sensor_msgs.msg import JointState
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node("plain_timer")
pub = node.create_publisher(JointState, "/plain_timer/joint_setpoints",
                            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
names = [f"panda_joint{k}" for k in range(1, 8)]
def tick():
    msg = JointState(name=names, position=[0.0] * 7, velocity=[0.0] * 7)
    msg.header.stamp = node.get_clock().now().to_msg()
    pub.publish(msg)
node.create_timer(1.0 / float(sys.argv[1]), tick)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, Exception):
    pass
"""


BARE_SUBSCRIBER = """
import statistics, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory
rclpy.init()
node = rclpy.create_node("bare_subscriber")
delays = []
def received(msg, info):
    delays.append(time.time_ns() - info["received_timestamp"])
    if len(delays) == int(sys.argv[1]):
        print(round(statistics.median(delays[1:])), flush=True)  # the first: matching
node.create_subscription(JointTrajectory, "/bare_subscriber/goals", received,
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
"""


def executor_delay(node, trials=20, pause=0.2):
    """Median seconds from the middleware's reception of a message to the Python callback in a
    bare rclpy node (one subscription, the default executor), messages `pause` s apart as goals
    from rest are: the part of the latency that no node of rclpy's escapes here."""
    process = subprocess.Popen([sys.executable, "-c", BARE_SUBSCRIBER, str(trials + 1)],
                               stdout=subprocess.PIPE, text=True)
    try:
        goals = node.create_publisher(JointTrajectory, "/bare_subscriber/goals",
                                      QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        while goals.get_subscription_count() == 0:
            time.sleep(0.05)
        time.sleep(0.5)
        for _ in range(trials + 1):
            goals.publish(JointTrajectory())
            time.sleep(pause)
        return int(process.stdout.readline()) * 1e-9
    finally:
        stop(process)


class BareLoop:
    """A MachineWatch (the node's tick loop with nothing to do, in a process of its own) running
    while a measurement runs: the ticks it misses are the machine's stalls, which no publisher
    escapes. `mark()` starts its count; `result()` is its ticks per second since then."""

    def __init__(self, rate):
        self.rate = rate
        self.watch = MachineWatch(rate)
        self.start = None

    def counts(self):
        report = self.watch.report()
        return report["sent"], report["missed"]

    def mark(self):
        self.start = self.counts()

    def result(self):
        """{'delivered': ticks/s, 'missed': ticks} since mark()."""
        sent, missed = (now - then for now, then in zip(self.counts(), self.start))
        return dict(delivered=self.rate * sent / (sent + missed), missed=missed)

    def close(self):
        self.watch.close()


def cpu_seconds(pid):
    """CPU seconds used by process `pid` and its children (the node's recording process)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    total = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    for children in glob.glob(f"/proc/{pid}/task/*/children"):
        with open(children) as f:
            for child in f.read().split():
                try:
                    total += cpu_seconds(int(child))
                except FileNotFoundError:  # it ended meanwhile
                    pass
    return total


def stop(process):
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()


def receive(node, topics, seconds, begin=lambda: None):
    """Setpoints received on each topic for `seconds`, once every topic delivers (`begin()` is
    called then): per topic an (K, 3) int64 array of the rmw reception time, the callback time
    and the stamp (ns)."""
    received = {topic: [] for topic in topics}
    subscriptions = [node.create_subscription(
        JointState, topic, lambda m, info, rows=received[topic]: rows.append(
            (info["received_timestamp"], time.time_ns(),
             stamp_ns(m.header.stamp))),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)) for topic in topics]
    end = time.monotonic() + 30
    while not all(received.values()) and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    for rows in received.values():
        rows.clear()
    begin()
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        rclpy.spin_once(node, timeout_sec=0.01)
    for subscription in subscriptions:
        node.destroy_subscription(subscription)
    return {topic: np.array(rows, dtype=np.int64) for topic, rows in received.items()}


def stream_statistics(times, rate):
    """Delivered setpoints per second of their own stamps (a backlog in this subscriber does not
    inflate it), and the period error (us) twice: between the times this process's middleware
    received them (the rmw `received_timestamp`: what a subscriber gets, before its own executor
    adds its delay), and between the times its Python callback ran."""
    period_ns = 1e9 / rate

    def error_us(arrivals):
        return np.abs(np.diff(arrivals) - period_ns) / 1e3

    at_reception, at_callback = error_us(times[:, 0]), error_us(times[:, 1])
    stamps = times[:, 2]
    return dict(delivered=(len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9),
                p50=np.percentile(at_reception, 50), p99=np.percentile(at_reception, 99),
                max=at_reception.max(), callback_p50=np.percentile(at_callback, 50))


def measure(node, topic, process, rate, seconds, begin=lambda: None):
    """Receive `topic` for `seconds`: stream_statistics and the CPU use of `process`."""
    start = {}

    def started():
        start.update(cpu=cpu_seconds(process.pid), t=time.monotonic())
        begin()

    times = receive(node, [topic], seconds, started)[topic]
    cpu = (cpu_seconds(process.pid) - start["cpu"]) / (time.monotonic() - start["t"])
    return dict(stream_statistics(times, rate), cpu=100 * cpu)


def node_state(node, seconds=1.5, server="/trajectory_server"):
    """The node's next `event: state` status as a dict (missed_ticks, scheduling, ...), or {}."""
    states = []
    sub = node.create_subscription(DiagnosticStatus, f"{server}/status",
                                   lambda m: states.append(key_values(m)),
                                   10)
    end = time.monotonic() + seconds
    while time.monotonic() < end and not any(s.get("event") == "state" for s in states):
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_subscription(sub)
    state = [s for s in states if s.get("event") == "state"]
    return state[-1] if state else {}


def latency(node, trials=20):
    """Seconds from publishing a goal to the stamp of the first setpoint of its plan (its t = 0,
    which the `accepted` status gives): the node publishes each setpoint within tens of
    microseconds of its stamp. Measured on the stamps, so that this subscriber's own backlog at
    1 kHz does not count. Each goal starts from rest (the one before has ended). One goal first,
    not counted: the first message on a new DDS connection takes ~0.1 s while it is matched."""
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    statuses = []
    node.create_subscription(DiagnosticStatus, "/trajectory_server/status",
                             lambda m: statuses.append(key_values(m)), qos)
    goals = node.create_publisher(JointTrajectory, "/trajectory_server/joint_trajectory", qos)
    while goals.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    results = []
    for i in range(trials + 1):
        tag = f"latency-{i}"
        msg = JointTrajectory(joint_names=["panda_joint1"])
        msg.header.frame_id = tag
        msg.points = [JointTrajectoryPoint(positions=[0.3 * (-1) ** i], time_from_start=Duration(
            sec=1))]
        sent_ns = time.time_ns()
        goals.publish(msg)
        end = time.monotonic() + 3
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
            accepted = [s for s in statuses if s.get("client_tag") == tag and
                        s.get("event") == "accepted"]
            if accepted:
                results.append(float(accepted[0]["start"]) - sent_ns * 1e-9)
                break
        end = time.monotonic() + 1.2
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    return np.array(results[1:])


def plan_after_idle(pause=0.1, trials=20):
    """Median us of planning the latency goal (quintic from the limits, joint 1 of 7 by 0.3 rad)
    in this process, back to back and each after `pause` s asleep: on this VM code that has not
    run for ~10 ms or more runs several times slower (caches gone cold), a busy-wait pause too."""
    from trajectory_server.interpolation import plan
    positions = np.zeros((2, 7))
    positions[1, 0] = 0.3
    limits = dict(max_velocity=np.full(7, 2.175), max_acceleration=np.full(7, 15.0))
    medians = []
    for wait in (0.0, pause):
        seconds = []
        for _ in range(trials):
            time.sleep(wait)
            began = time.perf_counter()
            plan(positions, None, "quintic", **limits)
            seconds.append(time.perf_counter() - began)
        medians.append(np.median(seconds) * 1e6)
    return medians


def row(publisher, rate, result, missed):
    print(f"| {publisher} | {rate:g} | {result['delivered']:.1f} | {missed} | "
          f"{result['p50']:.1f} | {result['p99']:.0f} | {result['max']:.0f} | "
          f"{result['callback_p50']:.1f} | {result['cpu']:.0f} |", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rates", default="100,500,1000")
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("bench_stream")
    print(f"# bench_stream: {args.seconds:g} s per rate, {os.cpu_count()} cores, "
          f"Python {sys.version.split()[0]}")
    print("| publisher | rate Hz | delivered /s | missed ticks | period error p50 us | p99 us | "
          "max us | p50 at the callback us | CPU % of a core |")
    print("|---|---|---|---|---|---|---|---|---|")
    rates = [float(r) for r in args.rates.split(",")]
    for rate in rates:
        lat = None
        for priority in (50, 0):
            server = subprocess.Popen([sys.executable, "-m", "trajectory_server", "--ros-args",
                                       "-p", f"rate_hz:={rate}", "-p",
                                       f"thread_priority:={priority}"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            bare = BareLoop(rate) if priority else None
            try:
                result = measure(node, "/trajectory_server/joint_setpoints", server, rate,
                                 args.seconds, bare.mark if bare else lambda: None)
                ceiling = bare.result() if bare else None
                state = node_state(node)
                if rate == max(rates) and priority:
                    lat = latency(node)
            finally:
                stop(server)
                if bare:
                    bare.close()
            row(f"trajectory_server ({state.get('scheduling', '?')})", rate, result,
                f"{state.get('missed_ticks', '?')} (whole run)")
            if ceiling:
                print(f"| bare tick loop, nothing to do, at the same time | {rate:g} | "
                      f"{ceiling['delivered']:.1f} | {ceiling['missed']} | - | - | - | - | - |")
        plain = subprocess.Popen([sys.executable, "-c", PLAIN_TIMER, str(rate)])
        try:
            result = measure(node, "/plain_timer/joint_setpoints", plain, rate, args.seconds)
        finally:
            stop(plain)
        row("plain rclpy timer", rate, result, "-")
        if lat is not None and len(lat):
            print(f"\nlatency goal -> first setpoint of its plan at {rate:g} Hz over {len(lat)} "
                  f"goals from rest: median {np.median(lat) * 1e3:.2f} ms, max "
                  f"{lat.max() * 1e3:.2f} ms (target <= {1e3 / rate + 1:.1f} ms)")
            hot, cold = plan_after_idle()
            print(f"its plan alone in this process: {hot:.0f} us back to back, {cold:.0f} us "
                  f"after 0.1 s idle; a bare rclpy node's executor, reception to callback: "
                  f"{executor_delay(node) * 1e3:.2f} ms\n")
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
