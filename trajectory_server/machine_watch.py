"""The machine's own stalls, measured beside a node: the node's tick loop with nothing to do, in
a process of its own. For the demo and the benchmarks (the node does not use it). No ROS
imports.
"""

import json
import subprocess
import sys

from .stream import TickLoop, stream_clock


class MachineWatch:
    """A TickLoop with nothing to do, in a process of its own, beside a node at the same rate, on
    the same clock and (if allowed) the same priority: the ticks it misses are the machine's own
    stalls (the VM paused), which no node escapes. `report()`: {'sent', 'missed', 'scheduling',
    'stalls': [(begin_ns, end_ns), ...]}, each stall the window from the last tick before a run
    of missed ticks to the first tick after it."""

    def __init__(self, rate_hz, priority=50):
        self.rate_hz = float(rate_hz)
        self._process = subprocess.Popen(
            [sys.executable, "-c", "from trajectory_server.machine_watch import _watch; _watch()",
             str(self.rate_hz), str(priority)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.pid = self._process.pid

    def report(self):
        self._process.stdin.write("\n")
        self._process.stdin.flush()
        report = json.loads(self._process.stdout.readline())
        report["stalls"] = [tuple(window) for window in report["stalls"]]
        return report

    def close(self):
        self._process.stdin.close()
        self._process.wait(timeout=10)

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def _watch():
    """MachineWatch's process: argv rate_hz, priority; a line on stdin asks for a report."""
    stalls, last = [], None

    def tick(k, deadline_ns):
        nonlocal last
        if last is not None and k > last + 1:
            stalls.append((loop.deadline_ns(last), deadline_ns))
        last = k

    loop = TickLoop(float(sys.argv[1]), stream_clock(), tick, priority=int(sys.argv[2]))
    loop.start()
    for _ in sys.stdin:
        print(json.dumps({"sent": loop.sent, "missed": loop.missed, "stalls": list(stalls),
                          "scheduling": loop.scheduling}), flush=True)
    loop.stop()
