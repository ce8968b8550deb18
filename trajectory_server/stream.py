"""A fixed-rate tick loop on absolute deadlines: no drift, missed ticks skipped and counted.

The ROS node runs one in its own thread. An rclpy timer alone drifts on these machines (its
overruns are dropped: bench/bench_stream.py measures ~93-96 % of 1 kHz delivered); here tick k
is due at epoch + k/rate exactly, the thread sleeps to shortly before it and busy-waits the rest.
(machine_watch runs one with nothing to do beside a node, for the demo and the benchmarks.)
No ROS imports.
"""

import os
import threading
import time

MAX_SPIN_NS = 1_000_000
"""The last stretch before a deadline is busy-waited: a fifth of the period, at most 1 ms (on
these VMs a sleep wakes up ~120 us late at the median and more than 200 us late one time in
ten). So the busy-wait costs about a fifth of a core at any rate."""
START_DELAY_NS = 50_000_000
"""Tick 0 is due this long after the loop is made, so that start-up work does not count as
missed ticks."""


def stream_clock():
    """A clock (integer ns) that reads the system clock (the ROS clock) as of its making and
    advances with the monotonic clock, as ros2_control's loop paces itself on a steady clock: a
    step of the system clock (NTP, a VM restored) then neither freezes nor jumps the stream; its
    stamps differ from the system clock by that step afterwards."""
    offset_ns = time.time_ns() - time.monotonic_ns()
    return lambda: time.monotonic_ns() + offset_ns


def realtime_priority(priority):
    """Put the calling thread under SCHED_FIFO at `priority` (1-99), as ros2_control's controller
    manager does for its loop: it then preempts the ordinary threads of every process on its core
    (the executor, DDS, the recorder, other nodes). Returns how the thread is scheduled, e.g.
    'SCHED_FIFO 50', or 'normal (...why not...)'. Needs root, CAP_SYS_NICE or an rtprio limit
    (`ulimit -r`, /etc/security/limits.conf); Linux only. The kernel's real-time throttling
    (sched_rt_runtime_us, 95 % by default) keeps a runaway loop from freezing a core."""
    if priority <= 0:
        return "normal"
    if not hasattr(os, "sched_setscheduler"):
        return "normal (SCHED_FIFO is not available on this platform)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as error:
        return (f"normal (SCHED_FIFO {priority} refused: {error.strerror}; allow it with an "
                f"rtprio limit, e.g. `ulimit -r {priority}`, or CAP_SYS_NICE)")
    return f"SCHED_FIFO {priority}"


class TickLoop:
    """Calls `tick(k, deadline_ns)` for k = 0, 1, 2, ... at deadline_ns = epoch_ns + k/rate
    (epoch_ns: by default START_DELAY_NS from now).

    `now_ns` is the clock the deadlines are on (the node's ROS clock). A tick that cannot start
    before the next one is due is skipped and counted in `missed`: a stall never produces a burst
    of late ticks. `priority` > 0 runs the loop's thread under SCHED_FIFO if the system allows
    it (`realtime_priority`); `scheduling` says what it got once `start()` has returned.
    """

    def __init__(self, rate_hz, now_ns, tick, epoch_ns=None, priority=0):
        self.rate_hz = float(rate_hz)
        self._now_ns = now_ns
        self._tick = tick
        self.epoch_ns = now_ns() + START_DELAY_NS if epoch_ns is None else epoch_ns
        self.missed = 0
        self.sent = 0
        self._spin_ns = min(MAX_SPIN_NS, round(0.2e9 / self.rate_hz))
        self._priority = priority
        self.scheduling = None
        self._started = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="trajectory_server-stream",
                                        daemon=True)

    def deadline_ns(self, k):
        """When tick k is due: epoch + k/rate, in integer nanoseconds."""
        return self.epoch_ns + round(k * 1e9 / self.rate_hz)

    def index_at_or_after(self, t_ns):
        """The first tick due at or after t_ns."""
        k = max(0, int((t_ns - self.epoch_ns) * self.rate_hz // 1e9))
        while self.deadline_ns(k) < t_ns:
            k += 1
        return k

    def start(self):
        self._thread.start()
        self._started.wait()

    def stop(self):
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)

    def _run(self):
        self.scheduling = realtime_priority(self._priority)
        self._started.set()
        k = 0
        while not self._stop.is_set():
            deadline = self.deadline_ns(k)
            remaining = deadline - self._now_ns()
            if remaining > self._spin_ns:
                if self._stop.wait((remaining - self._spin_ns) / 1e9):
                    break
            while self._now_ns() < deadline:
                pass
            now = self._now_ns()
            if now >= self.deadline_ns(k + 1):
                # The machine stalled past the next deadline: skip to the latest tick that is due.
                latest = self.index_at_or_after(now + 1) - 1
                self.missed += latest - k
                k = latest
                continue
            self._tick(k, deadline)
            self.sent += 1
            k += 1
