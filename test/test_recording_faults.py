"""Recording faults never reach the caller and never hang it: a file that exists, a folder that
cannot be written, /dev/full, a full disk, a writer process that dies or stalls. Each one goes to
on_error once, close() returns (its bound is a second in these states, a few seconds of no
progress for a stalled writer; the tests only guard against a hang), and `lost` counts exactly
the messages not in the file. A close under load waits for everything queued; messages dropped
for a full queue are counted, in `lost` and in the file's closing record. record_path_problem
names each bad path beforehand."""

import errno
import os
import pathlib
import random
import signal
import subprocess
import threading
import time

import pytest
from mcap.reader import make_reader
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

import trajectory_server.recording_writer as writer_module
from trajectory_server._cdr import message_size
from trajectory_server.recording import (CHUNK_SIZE, Recorder, read_recording,
                                         record_path_problem, serialize)

TOPIC = "/ts/joint_setpoints"
HANG = 60.0  # seconds after which a close counts as hung (its bound is far below)


def noise(k, joints=50):
    """Setpoint k with random positions: ~900 bytes that compress little."""
    msg = JointState(name=[f"j{i}" for i in range(joints)],
                     position=[random.random() for _ in range(joints)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 10_000_000, 10**9)
    return msg


def close_without_hanging(recorder, **options):
    """close() in a thread; fails the test if it has not returned after HANG seconds."""
    failure = []

    def run():
        try:
            recorder.close(**options)
        except BaseException as exc:  # anything at all escaping close is a failure
            failure.append(exc)
    closing = threading.Thread(target=run, daemon=True)
    closing.start()
    closing.join(HANG)
    assert not closing.is_alive(), "close() hung"
    assert not failure, failure


def wait_for(condition, seconds=HANG):
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def started(path, on_error=None):
    """A recorder whose writer process has its file open and has written one message."""
    recorder = Recorder(path, {"rate_hz": 100.0}, on_error=on_error)
    recorder.add_topic(TOPIC, JointState, QoSProfile(depth=10))
    recorder.write(TOPIC, noise(0, 2), 0, 0)
    wait_for(lambda: recorder.written == 1 or recorder.error is not None)
    return recorder


@pytest.fixture
def mount(tmp_path):
    """mount(options): a tmpfs mounted with `options` on a new folder; unmounted afterwards."""
    folders = []

    def mount_tmpfs(options):
        folder = tmp_path / f"mount{len(folders)}"
        folder.mkdir()
        result = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                                capture_output=True, text=True)
        if result.returncode:
            pytest.skip(f"cannot mount a tmpfs here: {result.stderr.strip()}")
        folders.append(folder)
        return folder
    yield mount_tmpfs
    for folder in folders:
        subprocess.run(["umount", "-l", str(folder)], check=False)


def fault_path(fault, tmp_path, mount):
    if fault == "existing file":
        (tmp_path / "run.mcap").write_bytes(b"an earlier run")
        return tmp_path / "run.mcap"
    if fault == "folder is a file":
        (tmp_path / "a_file").write_text("not a folder")
        return tmp_path / "a_file" / "runs" / "run.mcap"
    if fault == "read-only folder":
        return mount("ro,size=1m") / "run.mcap"
    if fault == "full disk":
        return mount("size=1m") / "run.mcap"
    return {"/proc": "/proc/run.mcap", "/dev/full": "/dev/full"}[fault]


ERRNOS = {"existing file": {errno.EEXIST}, "folder is a file": {errno.EEXIST, errno.ENOTDIR},
          "read-only folder": {errno.EROFS}, "full disk": {errno.ENOSPC},
          "/proc": {errno.ENOENT, errno.EACCES, errno.EPERM}, "/dev/full": {errno.EEXIST}}


@pytest.mark.parametrize("fault", list(ERRNOS))
def test_a_recording_fault_goes_to_on_error_and_close_returns(fault, tmp_path, mount):
    path = fault_path(fault, tmp_path, mount)
    before = path.read_bytes() if fault == "existing file" else None
    errors = []
    recorder = Recorder(path, {"rate_hz": 100.0}, on_error=errors.append)
    recorder.add_topic(TOPIC, JointState, QoSProfile(depth=10))
    count = 5000  # 2 MB of random doubles: more than the 1 MB disk; a chunk every 50
    sent = [noise(k) for k in range(count)]
    for k, msg in enumerate(sent):
        recorder.write(TOPIC, msg, k * 10_000_000, k * 10_000_000)
    wait_for(lambda: errors)
    for k in range(count, count + 10):  # after the failure: counted, never raised
        recorder.write(TOPIC, noise(k), k * 10_000_000, k * 10_000_000)
    close_without_hanging(recorder)
    assert len(errors) == 1 and recorder.error is errors[0]
    assert isinstance(errors[0], OSError) and errors[0].errno in ERRNOS[fault], errors[0]
    assert recorder.lost == count + 10 - recorder.written
    assert "failed" in recorder.describe() and f"{recorder.lost} messages lost" in \
        recorder.describe()
    if fault == "full disk":  # what reached the disk reads back, and is what `written` says
        recording = read_recording(path)
        assert recording.truncated and 0 < len(recording.messages) == recorder.written < count
        assert [list(m.message.position) for m in recording.messages] == \
            [list(msg.position) for msg in sent[:recorder.written]]
    else:
        assert recorder.written == 0
        assert fault != "existing file" or path.read_bytes() == before  # never overwritten
        assert record_path_problem(str(path)) is not None


def test_a_writer_process_that_dies_is_reported_and_close_returns(tmp_path):
    errors = []
    recorder = started(tmp_path / "died.mcap", errors.append)
    os.kill(recorder._process.pid, signal.SIGKILL)
    wait_for(lambda: errors)
    for k in range(1, 101):
        recorder.write(TOPIC, noise(k, 2), k, k)
    close_without_hanging(recorder)
    assert len(errors) == 1 and "exit code -9" in str(errors[0])
    assert recorder.written == 1 and recorder.lost == 100
    recording = read_recording(recorder.path)  # the chunk written before stays readable
    assert recording.truncated and len(recording.messages) == 1


def test_a_stalled_writer_is_given_up_after_its_bound(tmp_path):
    """SIGSTOP, as on a dead network disk: no progress for stall_timeout, so close kills it,
    says so, and counts what was not written."""
    errors = []
    recorder = started(tmp_path / "stalled.mcap", errors.append)
    os.kill(recorder._process.pid, signal.SIGSTOP)
    for k in range(1, 1001):
        recorder.write(TOPIC, noise(k, 2), k, k)
    close_without_hanging(recorder, stall_timeout=0.5)
    assert len(errors) == 1 and "made no progress for 0.5 s" in str(errors[0])
    wait_for(lambda: recorder._process.poll() is not None)  # killed
    assert recorder.written == 1 and recorder.lost == 1000


def test_a_writer_that_never_starts_is_reported(tmp_path, monkeypatch):
    def no_process(*args, **kwargs):
        raise OSError(errno.EAGAIN, "Resource temporarily unavailable")

    monkeypatch.setattr(writer_module.subprocess, "Popen", no_process)
    errors = []
    recorder = Recorder(tmp_path / "none.mcap", {}, on_error=errors.append)
    recorder.add_topic(TOPIC, JointState, QoSProfile(depth=10))
    recorder.write(TOPIC, noise(0, 2), 0, 0)
    close_without_hanging(recorder)
    assert len(errors) == 1 and errors[0].errno == errno.EAGAIN and recorder.lost == 1
    assert not (tmp_path / "none.mcap").exists()


def test_an_on_error_that_raises_does_not_escape(tmp_path, capfd):
    existing = tmp_path / "run.mcap"
    existing.write_text("an earlier run")

    def on_error(error):
        raise RuntimeError("the caller's own bug")
    recorder = Recorder(existing, {}, on_error=on_error)
    recorder.add_topic(TOPIC, JointState, QoSProfile(depth=10))
    wait_for(lambda: recorder.error is not None)
    recorder.write(TOPIC, noise(0, 2), 0, 0)
    close_without_hanging(recorder)
    assert isinstance(recorder.error, FileExistsError)
    assert "the caller's own bug" in capfd.readouterr().err  # printed, not raised


def test_close_under_load_writes_everything_queued(tmp_path):
    """100,000 setpoints queued far faster than the writer process writes them (it needs a few
    seconds): close waits for all of them while the writer makes progress (the old close cut
    such a tail after 10 s, and said nothing)."""
    count = 100_000
    template = JointState(name=[f"panda_joint{i}" for i in range(1, 8)], position=[0.0] * 7,
                          velocity=[0.0] * 7)
    data = []
    for k in range(count):
        template.position[0], template.header.stamp.nanosec = k * 1e-3, k
        data.append(serialize_message(template))
    recorder = Recorder(tmp_path / "load.mcap", {})
    recorder.add_topic(TOPIC, JointState, QoSProfile(depth=10))
    for k, message in enumerate(data):
        recorder.write(TOPIC, message, k * 1_000_000, k * 1_000_000)
    close_without_hanging(recorder)
    assert recorder.error is None and recorder.lost == 0 and recorder.written == count
    recording = read_recording(recorder.path, tables=(TOPIC,))
    table = recording.tables[TOPIC]
    assert not recording.truncated and len(table) == count
    assert recording.closing == {"messages": count, "dropped": 0, "closed": True}
    assert table.log_time.tolist() == [k * 1_000_000 for k in range(count)]
    decoded = [m.message for m in table.messages()[::97]]  # every 97th: ~1000 decoded
    assert [(m.position[0], m.header.stamp.nanosec) for m in decoded] == \
        [(k * 1e-3, k) for k in range(0, count, 97)]


def test_messages_dropped_for_a_full_queue_are_counted_in_lost_and_in_the_file(
        tmp_path, monkeypatch):
    """The writer stopped: the pipe, then the queue (MAX_BACKLOG, made small) fill up, and
    further messages are dropped, never blocking the caller; once the writer goes on, close
    writes all that was queued and the closing record says how many were dropped."""
    monkeypatch.setattr(writer_module, "MAX_BACKLOG", 64 * 1024)
    recorder = started(tmp_path / "dropped.mcap")
    os.kill(recorder._process.pid, signal.SIGSTOP)
    try:
        messages = [serialize_message(noise(k, 7)) for k in range(1, 12_001)]  # ~3 MB
        for k, data in enumerate(messages, 1):
            recorder.write(TOPIC, data, k * 10_000_000, k * 10_000_000)
            if k == 4000:
                time.sleep(0.5)  # the feeding thread blocks on the full pipe
        dropped = recorder.lost
    finally:
        os.kill(recorder._process.pid, signal.SIGCONT)
    close_without_hanging(recorder)
    assert recorder.error is None and 0 < dropped < 12_000
    assert recorder.lost == dropped and recorder.written == 12_001 - dropped
    assert f"{dropped} messages lost" in recorder.describe()
    recording = read_recording(recorder.path)
    assert len(recording.messages) == recorder.written
    assert recording.closing == {"messages": recorder.written, "dropped": dropped,
                                 "closed": True}
    sent = iter(data[:message_size(data, JointState)] for data in messages)
    assert all(any(kept.data == data for data in sent) for kept in recording.messages[1:])


@pytest.mark.parametrize("value", ["", "runs/", "a/b/c/run.mcap", "run.mcap"])
def test_record_path_problem_accepts_what_a_recorder_can_create(value, tmp_path,
                                                                monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert record_path_problem(value) is None
    assert os.listdir(tmp_path) == []  # the probe file is gone, no folder was made
    with Recorder(value, {}) as recorder:
        pass
    assert recorder.error is None and recorder.path.is_file()
    if not value:
        assert recorder.path.parent == pathlib.Path("runs")


@pytest.mark.parametrize("fault", list(ERRNOS))
def test_record_path_problem_names_the_parameter_and_the_fault(fault, tmp_path, mount):
    if fault == "full disk":
        pytest.skip("a full disk fails when written, not beforehand")
    path = str(fault_path(fault, tmp_path, mount))
    problem = record_path_problem(path)
    assert problem.startswith(f"record_path {path!r}: ") and "\n" not in problem


@pytest.mark.parametrize("value", [None, 3, b"run.mcap", "run\0.mcap"])
def test_record_path_problem_of_values_that_are_no_path(value):
    problem = record_path_problem(value)
    assert problem.startswith("record_path must ")


def test_chunks_close_by_size_too(tmp_path):
    """Messages of ~30 kB at one log time: a chunk is closed once it passes CHUNK_SIZE (or
    CHUNK_PERIOD of the wall clock), never much later."""
    messages = [serialize(noise(k, 2000)) for k in range(100)]
    recorder = Recorder(tmp_path / "big.mcap", {})
    recorder.add_topic(TOPIC, JointState, QoSProfile(depth=10))
    for data in messages:
        recorder.write(TOPIC, data, 0, 0)
    close_without_hanging(recorder)
    with open(recorder.path, "rb") as file:
        chunks = make_reader(file).get_summary().chunk_indexes
    largest = max(len(data) for data in messages) + 31  # a message record
    assert len(chunks) >= sum(len(data) for data in messages) // (CHUNK_SIZE + largest)
    assert all(c.uncompressed_size < CHUNK_SIZE + largest for c in chunks)
    assert [m.data for m in read_recording(recorder.path).messages] == messages
    assert recorder.written == 100
