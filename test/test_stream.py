"""The setpoint thread's scheduling: SCHED_FIFO when the system allows it, normal otherwise,
and the node says which (start-up log and every `state` status)."""

import gc
import os
import pathlib
import signal
import threading
import time

import pytest
from conftest import Harness, start_server, stop_server

from trajectory_server.machine_watch import MachineWatch
from trajectory_server.stream import TickLoop, realtime_priority


def _policy_in_thread(priority):
    """(what realtime_priority said, the thread's policy and priority afterwards)."""
    result = {}

    def run():
        result["said"] = realtime_priority(priority)
        result["policy"] = os.sched_getscheduler(0)
        result["priority"] = os.sched_getparam(0).sched_priority

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return result


def test_priority_zero_keeps_normal_scheduling():
    result = _policy_in_thread(0)
    assert result["said"] == "normal"
    assert result["policy"] == os.SCHED_OTHER


def test_a_refused_priority_says_why_and_leaves_the_thread_alone():
    result = _policy_in_thread(100)  # beyond SCHED_FIFO's 1..99: refused by any kernel
    assert result["said"].startswith("normal (SCHED_FIFO 100 refused: ")
    assert "ulimit -r" in result["said"]
    assert result["policy"] == os.SCHED_OTHER


def test_the_loop_thread_gets_the_scheduling_it_reports():
    seen = threading.Event()
    native = {}

    def tick(k, deadline_ns):
        native["policy"] = os.sched_getscheduler(0)
        native["priority"] = os.sched_getparam(0).sched_priority
        seen.set()

    loop = TickLoop(1000.0, time.time_ns, tick, priority=50)
    loop.start()
    try:
        assert loop.scheduling is not None  # known once start() returns
        assert seen.wait(5.0)
    finally:
        loop.stop()
    if loop.scheduling == "SCHED_FIFO 50":
        assert (native["policy"], native["priority"]) == (os.SCHED_FIFO, 50)
    else:  # not allowed here (no root, CAP_SYS_NICE or rtprio limit)
        assert loop.scheduling.startswith("normal (SCHED_FIFO 50 refused")
        assert native["policy"] == os.SCHED_OTHER


def _fifo_threads(pid):
    """Priorities of the process's threads that run under SCHED_FIFO."""
    found = []
    for task in pathlib.Path(f"/proc/{pid}/task").iterdir():
        try:
            if os.sched_getscheduler(int(task.name)) == os.SCHED_FIFO:
                found.append(os.sched_getparam(int(task.name)).sched_priority)
        except OSError:  # the thread ended meanwhile
            pass
    return found


@pytest.mark.parametrize("priority", [None, 0, 30])
def test_the_node_reports_its_setpoint_thread_scheduling(ros, priority):
    parameters = {} if priority is None else {"thread_priority": priority}
    process = start_server(**parameters)
    h = Harness(ros)
    try:
        h.wait_ready()
        assert h.spin_until(lambda: any(s.get("event") == "state" for s in h.client.statuses),
                            5.0)
        scheduling = next(s for s in h.client.statuses if s.get("event") == "state")["scheduling"]
        expected = 50 if priority is None else priority
        fifo = _fifo_threads(process.pid)
        if expected == 0:
            assert scheduling == "normal" and fifo == []
        elif scheduling == f"SCHED_FIFO {expected}":
            assert fifo == [expected]  # the setpoint thread, and only it
        else:
            assert scheduling.startswith(f"normal (SCHED_FIFO {expected} refused") and fifo == []
    finally:
        h.destroy()
        output = stop_server(process)
    assert f"setpoint thread: {scheduling}" in output
    assert "Traceback" not in output  # Ctrl-C stops the stream cleanly, even a SCHED_FIFO one


def test_the_machine_watch_reports_a_stall_of_its_process_as_a_window():
    """SIGSTOP of the watch's process for 0.6 s stands in for the VM pausing: its loop misses
    the ticks of that time, in one window that spans the stop."""
    with MachineWatch(100.0, priority=0) as watch:
        time.sleep(0.3)
        before_ns = time.time_ns()
        os.kill(watch.pid, signal.SIGSTOP)
        time.sleep(0.6)
        os.kill(watch.pid, signal.SIGCONT)
        after_ns = time.time_ns()
        time.sleep(0.2)
        report = watch.report()
    spanning = [(begin, end) for begin, end in report["stalls"]
                if begin <= before_ns + 10_000_000 and end >= after_ns - 10_000_000]
    assert len(spanning) == 1, report["stalls"]
    begin, end = spanning[0]
    assert 0.58 <= (end - begin) * 1e-9 <= (after_ns - before_ns) * 1e-9 + 0.2  # slow resume
    assert report["missed"] >= 58
    assert report["scheduling"] == "normal"


@pytest.mark.parametrize("step_s", [10.0, -10.0])
def test_a_step_of_the_system_clock_neither_jumps_nor_freezes_the_stream(ros, monkeypatch, step_s):
    """The node paces itself on the monotonic clock: a system clock stepped 10 s forward would
    otherwise skip ~1000 ticks at 100 Hz, and one stepped back would stop the stream for 10 s."""
    from trajectory_server.node import TrajectoryServer
    node = TrajectoryServer(namespace="/clock_step")
    try:
        time.sleep(0.3)
        sent, missed, now_ns = node._loop.sent, node._loop.missed, node._now_ns()
        real_time_ns = time.time_ns
        monkeypatch.setattr(time, "time_ns", lambda: real_time_ns() + round(step_s * 1e9))
        time.sleep(0.5)
        assert node._loop.sent - sent >= 25           # 50 due; this VM pauses now and then
        assert node._loop.missed - missed <= 25
        assert abs(node._now_ns() - now_ns - 0.5e9) < 0.2e9
    finally:
        node.shutdown()
        node.destroy_node()


def test_the_objects_of_start_up_are_out_of_the_collectors_sight(ros):
    """A full garbage collection that walks every object of the node (~20 ms, holding the GIL)
    would stall the stream for tens of ticks at 1 kHz: start-up's objects are frozen."""
    from trajectory_server.node import TrajectoryServer
    node = TrajectoryServer(namespace="/frozen")
    try:
        tracked = {id(o) for o in gc.get_objects()}
        assert id(node) not in tracked and id(node.robot) not in tracked
        assert gc.get_freeze_count() > 10_000
    finally:
        node.shutdown()
        node.destroy_node()
