"""The node records its run to MCAP; check, replay and plot work on the file (node, tools and
test in separate processes where they cross processes)."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
from conftest import Harness, start_server, stop_server

from trajectory_server.check import check
from trajectory_server.recording import read_recording

J1, J2 = "panda_joint1", "panda_joint2"


def recorded_run(ros, path, goals, stop=signal.SIGINT, group=False):
    """Start a recording node, send `goals` (joints, positions, times) one after the other, stop
    it with `stop` (sent to its process group, the recording process too, if `group`); returns
    the final statuses."""
    process = start_server(record=True, record_path=str(path), new_session=group)
    h = Harness(ros)
    finals = []
    try:
        h.wait_ready()
        for joints, positions, times in goals:
            finals.append(h.send(h.goal(joints, positions, times))[1])
        h.spin(0.3)
    finally:
        h.destroy()
        if stop == signal.SIGINT:
            stop_server(process)
        else:
            time.sleep(1.5)  # chunks close every 0.5 s: let one close after the last goal
            if group:
                os.killpg(process.pid, stop)
            else:
                process.send_signal(stop)
            process.wait(timeout=10)
    return finals


def test_a_recorded_run_opens_in_rosbags_and_checks_clean(ros, tmp_path):
    from rosbags.highlevel import AnyReader
    path = tmp_path / "run.mcap"
    finals = recorded_run(ros, path, [([J1, J2], [[0.4, -0.5]], [1.0]),
                                      ([J1], [[0.0]], None)])
    assert [f["event"] for f in finals] == ["succeeded", "succeeded"]
    recording = read_recording(path)
    assert not recording.truncated
    topics = set(recording.topics)
    for suffix in ("/joint_setpoints", "/status", "/planned_trajectory", "/joint_trajectory"):
        assert any(t.endswith(suffix) for t in topics), (suffix, topics)
    assert recording.parameters["max_velocity"] and recording.parameters["rate_hz"] == 100.0
    with AnyReader([path]) as reader:  # an indexed reader: the file was closed complete
        setpoints = [c for c in reader.connections if c.topic.endswith("/joint_setpoints")]
        decoded = [reader.deserialize(raw, c.msgtype)
                   for c, _, raw in reader.messages(connections=setpoints)]
    ours = [m.message for m in recording.on("/joint_setpoints")]
    assert len(decoded) == len(ours) > 100
    np.testing.assert_array_equal([d.position for d in decoded], [m.position for m in ours])
    report = check(path, {"max_missed_ticks": 10**6})  # stalls of this VM are not the point
    assert report.passed, report.format()
    assert [g.outcome for g in report.goals] == ["succeeded", "succeeded"]


def test_sigterm_closes_the_file_complete(ros, tmp_path):
    from rosbags.highlevel import AnyReader
    path = tmp_path / "terminated.mcap"
    recorded_run(ros, path, [([J1], [[0.3]], [0.5])], stop=signal.SIGTERM)
    assert not read_recording(path).truncated
    with AnyReader([path]) as reader:  # indexed: it needs the summary and footer
        assert reader.message_count > 50


def test_kill_9_of_node_and_writer_leaves_all_but_the_last_second_readable(ros, tmp_path):
    path = tmp_path / "killed.mcap"
    recorded_run(ros, path, [([J1], [[0.3]], [0.5])], stop=signal.SIGKILL, group=True)
    recording = read_recording(path)
    assert recording.truncated
    statuses = [{kv.key: kv.value for kv in m.message.values} for m in recording.on("/status")]
    assert any(s["event"] == "succeeded" for s in statuses)  # older than the last chunk
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "check", str(path),
                             "--max-missed-ticks", "1000000"], capture_output=True, text=True,
                            timeout=60)
    assert "TRUNCATED" in result.stdout.upper()
    assert result.returncode == 0, result.stdout


def test_kill_9_of_the_node_alone_leaves_a_complete_file(ros, tmp_path):
    """Its recording process sees the pipe close and finishes the file."""
    path = tmp_path / "killed.mcap"
    recorded_run(ros, path, [([J1], [[0.3]], [0.5])], stop=signal.SIGKILL)
    deadline = time.monotonic() + 10
    while read_recording(path).truncated and time.monotonic() < deadline:
        time.sleep(0.1)
    recording = read_recording(path)
    assert not recording.truncated
    statuses = [{kv.key: kv.value for kv in m.message.values} for m in recording.on("/status")]
    assert any(s["event"] == "succeeded" for s in statuses)
    report = check(path, {"max_missed_ticks": 10**6})
    assert report.passed, report.format()


def test_a_write_error_is_reported_and_the_node_streams_on(ros, tmp_path):
    blocker = tmp_path / "not_a_directory"
    blocker.write_text("a file where the recording folder should be")
    process = start_server(record=True, record_path=str(blocker / "run.mcap"))
    h = Harness(ros)
    try:
        h.wait_ready()
        # The failure happens at start-up, before this test listens: every state status says it.
        def failed():
            return [s for s in h.client.statuses if s["event"] == "state"
                    and s["recording"].startswith("failed")]
        assert h.spin_until(failed, 10)
        assert "not_a_directory" in failed()[0]["recording"]
        count = len(h.setpoints)
        tag, final = h.send(h.goal([J1], [[0.2]], [0.5]))
        assert final["event"] == "succeeded" and len(h.setpoints) > count + 40
    finally:
        h.destroy()
        output = stop_server(process)
    assert "recording stopped" in output


def test_replay_feeds_a_subscriber_what_was_recorded(ros, tmp_path):
    path = tmp_path / "run.mcap"
    recorded_run(ros, path, [([J1], [[0.3]], [0.5])])
    recorded = [m.message for m in read_recording(path).on("/joint_setpoints")]
    h = Harness(ros, "/trajectory_server")  # listens where the node published
    try:
        player = subprocess.Popen([sys.executable, "-m", "trajectory_server", "replay",
                                   str(path), "--topics", "/joint_setpoints", "--rate", "4"],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        h.spin_until(lambda: player.poll() is not None, 60)
        h.spin(0.5)
        assert player.returncode == 0, player.stdout.read()
    finally:
        h.destroy()
    got = [s for s in h.setpoints]
    assert len(got) >= 0.95 * len(recorded)
    stamps = {(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec): np.array(m.position)
              for m in recorded}
    for stamp, position, _, _ in got:
        np.testing.assert_array_equal(position, stamps[stamp])


def test_plot_a_recording_and_compare_the_interpolators(ros, tmp_path):
    path = tmp_path / "run.mcap"
    recorded_run(ros, path, [([J1], [[0.3]], [0.5])])
    out = tmp_path / "run.png"
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "plot", str(path), "-o",
                             str(out)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 10_000
    goal = tmp_path / "goal.yaml"
    goal.write_text("{joint_names: [panda_joint1, panda_joint2], points: ["
                    "{positions: [0.0, -0.5]}, {positions: [0.6, -0.2], time_from_start: "
                    "{sec: 1}}, {positions: [0.2, -0.4], time_from_start: {sec: 2}}]}")
    compare = tmp_path / "compare.png"
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "plot", "--compare",
                             str(goal), "-o", str(compare)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert compare.stat().st_size > 10_000
    not_mcap = tmp_path / "nope.mcap"
    not_mcap.write_text("hello")
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "check", str(not_mcap)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert os.path.exists(not_mcap)
