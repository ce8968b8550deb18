"""The MCAP recorder: files that rosbags opens with the values written, rosbag2's layout
(profile, schemas, QoS metadata, summary, compressed chunks, our metadata record), streaming
reads of files cut off by kill -9, and write errors that reach on_error instead of the caller.
No ROS node or DDS: messages are made directly and written at made-up times."""

import os
import pathlib
import signal
import struct
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader, AnyReaderError
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from trajectory_server import _cdr
from trajectory_server.recording import (CHUNK_PERIOD, DEFINITION_SEPARATOR, DamagedRecording,
                                         Recorder, RecordingError, default_path,
                                         message_definition, read_recording, serialize)
from trajectory_server.recording_schema import _dependencies

T0 = 1_700_000_000_000_000_000  # ns
PARAMETERS = {"robot": "panda", "rate_hz": 100.0, "max_velocity": [2.175] * 4 + [2.61] * 3,
              "initial_positions": np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]),
              "pass_through": False, "blend_acceleration": None, "max_points": 10000}
QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan",
            "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
TOPICS = {"/ts/joint_setpoints": (JointState, RELIABLE), "/ts/status": (DiagnosticStatus, RELIABLE),
          "/ts/planned_trajectory": (JointTrajectory, LATCHED)}


def setpoint(k):
    """Setpoint k, as the node sends it: positions and velocities, effort empty."""
    msg = JointState(name=[f"panda_joint{i}" for i in range(1, 8)],
                     position=[0.1 * k + i for i in range(7)], velocity=[0.5 - i for i in range(7)])
    ns = T0 + k * 10_000_000
    msg.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
    return msg


def status():
    return DiagnosticStatus(level=DiagnosticStatus.WARN, name="/ts", message="replaced",
                            hardware_id="panda",
                            values=[KeyValue(key="event", value="preempted"),
                                    KeyValue(key="goal_id", value="3")])


def trajectory():
    """Positions-only points end in empty float64 sequences, mid-message and at the end."""
    msg = JointTrajectory(joint_names=["panda_joint1", "panda_joint2"])
    msg.header.stamp = Time(sec=1_700_000_000, nanosec=5)
    msg.points = [JointTrajectoryPoint(positions=[0.1, 0.2], time_from_start=Duration()),
                  JointTrajectoryPoint(positions=[0.3, 0.4], velocities=[0.0, 0.0],
                                       time_from_start=Duration(sec=1, nanosec=500))]
    return msg


def record(path, seconds=1.0, parameters=PARAMETERS):
    """A recording with setpoints at 100 Hz of log time, one status and one plan; returns
    the path written and [(topic, msg, log time, publish time)]."""
    written = []
    with Recorder(path, parameters) as recorder:
        for topic, (msg_type, qos) in TOPICS.items():
            recorder.add_topic(topic, msg_type, qos)
        for k in range(round(seconds * 100)):
            written.append(("/ts/joint_setpoints", setpoint(k), T0 + k * 10_000_000 + 7_000,
                            T0 + k * 10_000_000 + 5_000))
            if k == 3:
                written.append(("/ts/status", status(), T0 + 30_100_000, T0 + 30_050_000))
                written.append(("/ts/planned_trajectory", trajectory(), T0 + 30_200_000,
                                T0 + 30_150_000))
        for item in written:
            recorder.write(*item)
    return recorder.path, written


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    return record(tmp_path_factory.mktemp("rec") / "run.mcap")


def same_joint_state(a, b):
    return (a.header.stamp.sec == b.header.stamp.sec
            and a.header.stamp.nanosec == b.header.stamp.nanosec
            and list(a.name) == list(b.name) and list(a.position) == list(b.position)
            and list(a.velocity) == list(b.velocity) and len(a.effort) == len(b.effort) == 0)


def test_rosbags_reads_the_values_written(recorded):
    path, written = recorded
    with AnyReader([path]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            t: f"{m.__module__.split('.')[0]}/msg/{m.__name__}" for t, (m, _) in TOPICS.items()}
        read = [(c.topic, reader.deserialize(raw, c.msgtype), t)
                for c, t, raw in reader.messages()]
    assert [(topic, t) for topic, _, t in read] == sorted(
        [(topic, log) for topic, _, log, _ in written], key=lambda x: x[1])
    by_time = {log: msg for _, msg, log, _ in written}
    for topic, msg, t in read:
        expected = by_time[t]
        if topic.endswith("/joint_setpoints"):
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == \
                (expected.header.stamp.sec, expected.header.stamp.nanosec)
            assert list(msg.name) == list(expected.name)
            assert msg.position.tolist() == list(expected.position)
            assert msg.velocity.tolist() == list(expected.velocity)
            assert msg.effort.size == 0
        elif topic.endswith("/status"):
            assert (msg.level, msg.name, msg.message, msg.hardware_id) == \
                (1, "/ts", "replaced", "panda")
            assert [(kv.key, kv.value) for kv in msg.values] == \
                [("event", "preempted"), ("goal_id", "3")]
        else:
            assert msg.joint_names == ["panda_joint1", "panda_joint2"]
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 5)
            assert [p.positions.tolist() for p in msg.points] == [[0.1, 0.2], [0.3, 0.4]]
            assert [p.velocities.tolist() for p in msg.points] == [[], [0.0, 0.0]]
            assert [(p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points] \
                == [(0, 0), (1, 500)]


def test_file_layout_is_rosbag2s(recorded):
    path, written = recorded
    with open(path, "rb") as file:
        reader = make_reader(file)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
    for schema in summary.schemas.values():
        assert schema.encoding == "ros2msg"
        package, kind, name = schema.name.split("/")
        assert kind == "msg"
        text = schema.data.decode()
        own = (pathlib.Path(sys.prefix) / "share" / package / "msg" / f"{name}.msg").read_text()
        assert text.startswith(own)
        assert f"\n{DEFINITION_SEPARATOR}\nMSG: std_msgs/Header\n" in text or \
            name == "DiagnosticStatus"
    assert {s.name for s in summary.schemas.values()} == {
        "sensor_msgs/msg/JointState", "diagnostic_msgs/msg/DiagnosticStatus",
        "trajectory_msgs/msg/JointTrajectory"}
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        profiles = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert isinstance(profiles, list) and profiles
        for profile in profiles:
            assert set(profile) == QOS_KEYS
            assert profile["reliability"] == "reliable" and profile["history"] == "keep_last"
            for key in ("deadline", "lifespan", "liveliness_lease_duration"):
                assert set(profile[key]) == {"sec", "nsec"}
        expected = "transient_local" if channel.topic.endswith("/planned_trajectory") \
            else "volatile"
        assert profiles[0]["durability"] == expected
    statistics = summary.statistics
    assert statistics.message_count == len(written)
    assert statistics.channel_count == 3 and statistics.schema_count == 3
    assert statistics.message_start_time == min(w[2] for w in written)
    assert statistics.message_end_time == max(w[2] for w in written)
    assert summary.chunk_indexes and statistics.chunk_count == len(summary.chunk_indexes)
    for index in summary.chunk_indexes:
        assert index.compression == "zstd" and index.compressed_size < index.uncompressed_size
    # one second of log time: the chunks close every CHUNK_PERIOD of log time
    assert len(summary.chunk_indexes) >= int(1.0 / CHUNK_PERIOD)
    [record] = [m for m in metadata if m.name == "trajectory_server"]
    assert record.metadata["max_velocity"] == "[2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]"
    assert record.metadata["robot"] == "panda"
    assert record.metadata["blend_acceleration"] == "null"
    assert yaml.safe_load(record.metadata["initial_positions"]) == \
        PARAMETERS["initial_positions"].tolist()


def test_read_recording_decodes_into_our_classes(recorded):
    path, written = recorded
    recording = read_recording(path)
    assert not recording.truncated and recording.profile == "ros2"
    assert recording.parameters["max_velocity"] == PARAMETERS["max_velocity"]
    assert recording.parameters["rate_hz"] == 100.0
    assert recording.parameters["blend_acceleration"] is None
    assert [(m.topic, m.log_time, m.publish_time) for m in recording.messages] == \
        [(topic, log, publish) for topic, _, log, publish in written]
    for recorded_message, (_, msg, _, _) in zip(recording.messages, written):
        assert type(recorded_message.message) is type(msg)
        if isinstance(msg, JointState):
            assert same_joint_state(recorded_message.message, msg)
        else:
            assert recorded_message.message == msg
    assert len(recording.on("/joint_setpoints")) == 100


def test_message_definition_dependencies():
    text = message_definition(JointTrajectory)
    assert [line for line in text.splitlines() if line.startswith("MSG: ")] == [
        "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time",
        "MSG: trajectory_msgs/JointTrajectoryPoint", "MSG: builtin_interfaces/Duration"]
    assert text.count(DEFINITION_SEPARATOR + "\n") == 4
    crafted = textwrap.dedent("""\
        # a comment naming other_msgs/Ignored
        uint8 CONSTANT=1
        string<=10 bounded_name
        int32[3] fixed
        geometry_msgs/Pose[<=5] poses   # bounded sequence
        Local[] locals
        geometry_msgs/msg/Twist twist
        builtin_interfaces/Time[] stamps
        """)
    assert _dependencies(crafted, "pkg") == ["builtin_interfaces/Time", "geometry_msgs/Pose",
                                             "geometry_msgs/Twist", "pkg/Local"]


def hand_laid_joint_state():
    """A JointState and, laid out by hand by the CDR rules (body offsets: each primitive
    aligned to its size, strings and sequences after a uint32 length, no alignment for the
    items of an empty sequence), where each value lies in its bytes (4-byte header added)."""
    msg = JointState(name=["a", "bc"], position=[1.5, -2.0], velocity=[], effort=[])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 17, 25
    msg.header.frame_id = "f"
    body = {"header": [(0, 4), (4, 8), (8, 14)],  # sec, nanosec, frame_id: 4 + "f\0"
            "name": [(16, 20), (20, 26), (28, 35)],  # count at 16 (aligned), "a\0", "bc\0"
            "position": [(36, 40), (40, 56)],  # count; two doubles at 40 (8-aligned)
            "velocity": [(56, 60), (60, 60)], "effort": [(60, 64), (64, 64)]}
    return msg, {field: [(4 + b, 4 + e) for b, e in spans] for field, spans in body.items()}


def test_cdr_sizes_and_spans_follow_the_layout_rules():
    msg, spans = hand_laid_joint_state()
    data = serialize_message(msg)
    assert _cdr.field_spans(data, JointState) == spans
    assert _cdr.message_size(data, JointState) == 68 < len(data)  # rclpy pads the end
    assert serialize(msg) == data[:68]
    (sec, _), (nanosec, _), (frame, end) = spans["header"]
    assert int.from_bytes(data[sec:sec + 4], "little") == 17
    assert int.from_bytes(data[nanosec:nanosec + 4], "little") == 25
    assert data[frame + 4:end] == b"f\0"
    begin, end = spans["position"][1]
    assert np.frombuffer(data[begin:end], "<f8").tolist() == [1.5, -2.0]



@pytest.mark.parametrize("msg", [
    JointState(name=["j1", "joint_2"], position=[0.1, 0.2], velocity=[0.0, 1.0], effort=[]),
    JointState(), JointState(name=["j"], position=[1.0], effort=[2.0]),
    JointTrajectory(joint_names=["a", "b"], points=[JointTrajectoryPoint(
        positions=[1.0, 2.0], accelerations=[3.0], time_from_start=Duration(sec=1))]),
    DiagnosticStatus(level=b"\x01", name="x", values=[KeyValue(key="k", value="v")])])
def test_cdr_sizes_agree_with_rosbags(msg):
    """rosbags (a peer implementation) refuses CDR bytes of any other length than the
    message's own, and serializes the message to that length."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
    data = serialize_message(msg)
    size = _cdr.message_size(data, type(msg))
    decoded = store.deserialize_cdr(data[:size], name)
    assert len(store.serialize_cdr(decoded, name)) == size


@pytest.mark.parametrize("damage", ["short", "huge name count", "huge string"])
def test_cdr_bytes_shorter_than_their_lengths_raise_at_once(damage):
    msg, spans = hand_laid_joint_state()
    data = bytearray(serialize_message(msg))
    if damage == "short":
        data = data[:50]
    else:
        at = spans["name"][0][0] if damage == "huge name count" else spans["name"][1][0]
        data[at:at + 4] = (2**32 - 1).to_bytes(4, "little")
    for measure in (_cdr.message_size, _cdr.field_spans):
        with pytest.raises(_cdr.CdrError, match="too few"):
            measure(bytes(data), JointState)


def test_directory_gets_a_timestamped_file(tmp_path):
    with Recorder(tmp_path, {}) as recorder:
        pass
    assert recorder.path.parent == tmp_path
    assert recorder.path.name.startswith("trajectory_server_") and recorder.path.suffix == ".mcap"
    assert recorder.path.is_file() and recorder.error is None
    assert default_path().parent == pathlib.Path("runs")
    assert default_path().name.startswith("trajectory_server_")


def chunk_indexes(data):
    import io
    return make_reader(io.BytesIO(data)).get_summary().chunk_indexes


def test_cut_file_reads_to_its_last_complete_chunk(tmp_path):
    path, written = record(tmp_path / "long.mcap", seconds=3.0)
    data = path.read_bytes()
    chunks = chunk_indexes(data)
    middle = chunks[len(chunks) // 2]
    size = middle.chunk_start_offset + middle.chunk_length // 2  # half of a chunk is left
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:size])
    recording = read_recording(cut)
    assert recording.truncated
    end = chunks[len(chunks) // 2 - 1].message_end_time
    expected = [(t, log) for t, _, log, _ in written if log <= end]
    assert [(m.topic, m.log_time) for m in recording.messages] == expected
    assert 0 < len(expected) < len(written)
    assert recording.parameters["robot"] == "panda"
    with pytest.raises(AnyReaderError):
        with AnyReader([cut]) as reader:
            list(reader.messages())
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == len(written)


def test_an_idle_recorder_still_closes_its_chunk(tmp_path):
    """One message, then nothing: the chunk is closed by the wall clock, so the message is in
    the file while the recorder is still open (polled: the writer process may take a second to
    start on a loaded machine; without the wall-clock close it would never appear)."""
    snapshot = tmp_path / "snapshot.mcap"
    with Recorder(tmp_path / "idle.mcap", {}) as recorder:
        recorder.add_topic("/ts/joint_setpoints", JointState, RELIABLE)
        recorder.write("/ts/joint_setpoints", setpoint(0), T0, T0)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            time.sleep(CHUNK_PERIOD / 5)
            if recorder.path.exists():
                snapshot.write_bytes(recorder.path.read_bytes())
                if read_recording(snapshot).messages:
                    break
    recording = read_recording(snapshot)
    assert recording.truncated and len(recording.messages) == 1


WRITER = textwrap.dedent("""\
    import sys, time
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from trajectory_server.recording import Recorder
    recorder = Recorder(sys.argv[1], {"rate_hz": 1000.0})
    recorder.add_topic("/ts/joint_setpoints", JointState, QoSProfile(depth=10))
    start = time.monotonic()
    k = 0
    while True:
        now = time.time_ns()
        msg = JointState(name=["j"], position=[k * 1e-3], velocity=[1.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 10**9)
        recorder.write("/ts/joint_setpoints", msg, now, now)
        if k == 0 or time.monotonic() - start > 2.5 and not sys.stdout.closed:
            print(now, flush=True)
            if k:
                sys.stdout.close()
        k += 1
        time.sleep(0.001)
    """)


def _killed_writer(tmp_path, whole_group):
    """Run WRITER for 2.5 s, then kill -9 it (with its writer process if `whole_group`);
    returns the file, the first log time and the log time 2.5 s in."""
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE,
                             text=True, start_new_session=True)
    try:
        first_ns = int(child.stdout.readline())
        ready_ns = int(child.stdout.readline())  # 2.5 s of writing
    finally:
        if whole_group:
            os.killpg(child.pid, signal.SIGKILL)
        else:
            child.send_signal(signal.SIGKILL)
        child.wait()
    return path, first_ns, ready_ns


def _assert_none_missing(recording, first_ns, ready_ns):
    times = [m.log_time for m in recording.messages]
    assert times[0] == first_ns
    # chunks close every CHUNK_PERIOD of wall time; 0.5 s more for a stalled VM
    assert times[-1] >= ready_ns - (CHUNK_PERIOD + 0.5) * 1e9
    positions = [m.message.position[0] for m in recording.messages]
    assert positions == pytest.approx(np.arange(len(positions)) * 1e-3)  # none missing


def test_kill_9_of_both_processes_leaves_all_but_the_last_second_readable(tmp_path):
    path, first_ns, ready_ns = _killed_writer(tmp_path, whole_group=True)
    recording = read_recording(path)
    assert recording.truncated
    _assert_none_missing(recording, first_ns, ready_ns)
    with pytest.raises(AnyReaderError):
        with AnyReader([path]) as reader:
            list(reader.messages())


def test_kill_9_of_the_recording_process_leaves_a_complete_file(tmp_path):
    """The writer process sees its pipe close and finishes the file: summary and footer."""
    path, first_ns, ready_ns = _killed_writer(tmp_path, whole_group=False)
    deadline = time.monotonic() + 10
    while read_recording(path).truncated and time.monotonic() < deadline:
        time.sleep(0.1)
    recording = read_recording(path)
    assert not recording.truncated
    _assert_none_missing(recording, first_ns, ready_ns)
    with AnyReader([path]) as reader:  # indexed: it needs the summary
        assert reader.message_count == len(recording.messages)
    # what its caller had queued is unknown: the closing record says it was not closed
    assert recording.closing == {"messages": len(recording.messages), "dropped": None,
                                 "closed": False}


DISK_FULL = textwrap.dedent("""\
    import resource, signal, sys
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState
    from trajectory_server.recording import Recorder
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    errors = []
    recorder = Recorder(sys.argv[1], {}, on_error=errors.append)
    recorder.add_topic("/ts/joint_setpoints", JointState, QoSProfile(depth=10))
    for k in range(5000):  # 50 s of log time at 100 Hz: about 0.2 MB
        msg = JointState(name=["a", "b"], position=[k * 1.0, 2.0], velocity=[k * 0.5, 0.0])
        recorder.write("/ts/joint_setpoints", msg, k * 10_000_000, k * 10_000_000)
    recorder.close()
    print(len(errors), type(errors[0]).__name__ if errors else "", errors[0].errno if errors else 0)
    """)


def test_full_disk_goes_to_on_error_once(tmp_path):
    path = tmp_path / "full.mcap"
    result = subprocess.run([sys.executable, "-c", DISK_FULL, str(path)], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    count, kind, errno = result.stdout.split()
    assert (count, kind) == ("1", "OSError") and int(errno) == 27  # EFBIG: file too large
    recording = read_recording(path)  # what was written before the error stays readable
    assert recording.truncated and recording.messages


def test_not_mcap_raises_recording_error(tmp_path):
    path = tmp_path / "text.mcap"
    path.write_text("hello\n")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        read_recording(path)
    with pytest.raises(ValueError):
        read_recording(path)


def test_write_never_blocks_on_a_stalled_writer(tmp_path):
    """write() only queues: with the writer process stopped (SIGSTOP), 2000 writes still take a
    few milliseconds, though the pipe to it fills up; once it goes on, every one is written."""
    recorder = Recorder(tmp_path / "slow.mcap", {})
    recorder.add_topic("/ts/joint_setpoints", JointState, RELIABLE)
    messages = [serialize_message(setpoint(k)) for k in range(2000)]  # ~200 kB: > a pipe
    os.kill(recorder._process.pid, signal.SIGSTOP)
    try:
        began = time.perf_counter()
        for k, data in enumerate(messages):
            recorder.write("/ts/joint_setpoints", data, T0 + k, T0 + k)
        spent = time.perf_counter() - began
        time.sleep(0.2)  # the feeding thread is now blocked on the full pipe
    finally:
        os.kill(recorder._process.pid, signal.SIGCONT)
    recorder.close()
    assert spent < 0.5
    recording = read_recording(recorder.path)
    assert [m.data for m in recording.messages] == [serialize(setpoint(k)) for k in range(2000)]


def written_setpoints(written, suffix="/joint_setpoints"):
    return [(topic, log, publish) for topic, _, log, publish in written if topic.endswith(suffix)]


def table_rows(table):
    """(topic, log time, publish time, bytes) of each row of a Table, from its blocks."""
    return [(block.topic, int(log), int(publish), row.tobytes())
            for block in table.blocks
            for log, publish, row in zip(block.log_time, block.publish_time, block.data)]


def as_rows(messages):
    return [(m.topic, m.log_time, m.publish_time, m.data) for m in messages]


def interleaved(path):
    """3 s at 100 Hz of setpoints on /ts, a status after every 7th, a setpoint on a second
    node's /other/joint_setpoints after every 11th, and from setpoint 150 on a longer
    frame_id (a new size); returns the path and what was written."""
    written = []
    with Recorder(path, PARAMETERS) as recorder:
        for topic, (msg_type, qos) in TOPICS.items():
            recorder.add_topic(topic, msg_type, qos)
        recorder.add_topic("/other/joint_setpoints", JointState, RELIABLE)
        for k in range(300):
            msg = setpoint(k)
            if k >= 150:
                msg.header.frame_id = "base_link"  # 8 bytes more, after alignment
            log = T0 + k * 10_000_000
            written.append(("/ts/joint_setpoints", msg, log + 7_000, log + 5_000))
            if k % 7 == 0:
                written.append(("/ts/status", status(), log + 8_000, log + 6_000))
            if k % 11 == 0:
                written.append(("/other/joint_setpoints", setpoint(-k), log + 9_000, log + 1))
        for item in written:
            recorder.write(*item)
    return recorder.path, written


def test_table_holds_what_the_messages_hold(tmp_path):
    path, written = interleaved(tmp_path / "mixed.mcap")
    plain = read_recording(path)
    tabled = read_recording(path, tables=("/joint_setpoints",))
    table = tabled.tables["/joint_setpoints"]
    assert table_rows(table) == as_rows(plain.on("/joint_setpoints"))
    assert [row[:3] for row in table_rows(table)] == written_setpoints(written)
    assert table.log_time.tolist() == [log for _, log, _ in written_setpoints(written)]
    assert table.publish_time.tolist() == [p for _, _, p in written_setpoints(written)]
    assert table.log_time.dtype == table.publish_time.dtype == np.int64
    assert len(table) == 300 + 28
    assert as_rows(tabled.messages) == as_rows(plain.on("/status"))  # the rest as before
    assert not tabled.on("/joint_setpoints")
    # blocks: one channel and one size each, split at chunks, statuses and the size change
    chunks = len(chunk_indexes(path.read_bytes()))
    kinds = {(block.topic, block.data.shape[1]) for block in table.blocks}
    assert len(kinds) == 3  # /ts without frame_id, /ts with it, /other
    assert len(table.blocks) >= chunks + 300 // 7
    for block in table.blocks:
        assert block.data.ndim == 2 and len(block.log_time) == len(block.data)
    decoded = [m.message for m in table.messages()]
    expected = [msg for topic, msg, _, _ in written if topic.endswith("/joint_setpoints")]
    assert all(same_joint_state(a, b) and a.header.frame_id == b.header.frame_id
               for a, b in zip(decoded, expected, strict=True))


def test_table_of_a_cut_file_reads_to_its_last_complete_chunk(tmp_path):
    path, written = interleaved(tmp_path / "long.mcap")
    data = path.read_bytes()
    chunks = chunk_indexes(data)
    middle = chunks[len(chunks) // 2]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:middle.chunk_start_offset + middle.chunk_length // 2])
    recording = read_recording(cut, tables=("/joint_setpoints",))
    assert recording.truncated and recording.parameters["robot"] == "panda"
    end = chunks[len(chunks) // 2 - 1].message_end_time
    expected = [row for row in written_setpoints(written) if row[1] <= end]
    assert 0 < len(expected) < 300
    assert [row[:3] for row in table_rows(recording.tables["/joint_setpoints"])] == expected


def test_messages_outside_chunks_go_to_the_table(tmp_path):
    """An unchunked file (not what the Recorder writes, but valid MCAP)."""
    from mcap.writer import Writer
    path = tmp_path / "flat.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream, use_chunking=False)
        writer.start(profile="ros2")
        schema = writer.register_schema("sensor_msgs/msg/JointState", "ros2msg",
                                        message_definition(JointState).encode())
        channel = writer.register_channel("/ts/joint_setpoints", "cdr", schema)
        for k in range(5):
            writer.add_message(channel, T0 + k, serialize(setpoint(k)), T0 - k)
        writer.finish()
    table = read_recording(path, tables=("/joint_setpoints",)).tables["/joint_setpoints"]
    assert table_rows(table) == as_rows(read_recording(path).messages)
    assert table.log_time.tolist() == [T0 + k for k in range(5)]
    assert table.publish_time.tolist() == [T0 - k for k in range(5)]


def test_damaged_chunk_raises_with_its_offset(recorded, tmp_path):
    path, _ = recorded
    data = bytearray(path.read_bytes())
    chunk = chunk_indexes(bytes(data))[1]
    at = chunk.chunk_start_offset + chunk.chunk_length // 2
    data[at] ^= 0xFF
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    for tables in ((), ("/joint_setpoints",)):
        with pytest.raises(RecordingError, match=f"damaged record .* at byte "
                                                 f"{chunk.chunk_start_offset}:"):
            read_recording(damaged, tables=tables)


@pytest.fixture(scope="module")
def three_seconds(tmp_path_factory):
    """A complete recording of 3 s (six chunks), its bytes and its chunk indexes."""
    path, _ = record(tmp_path_factory.mktemp("rec") / "three.mcap", seconds=3.0)
    data = path.read_bytes()
    return path, data, chunk_indexes(data)


def _at(data, offset, fmt, value):
    struct.pack_into(fmt, data, offset, value)


HEADER = 9  # a record's opcode and length
# chunk record body: start, end, uncompressed size, CRC, compression name, data length, data
UNCOMPRESSED, DATA_LENGTH = HEADER + 16, HEADER + 8 + 8 + 8 + 4 + 4 + 4  # "zstd"
EDITS = {  # name -> edit(data, chunk): the middle chunk's sizes, as a bad disk might leave them
    "record length longer": lambda d, c: _at(d, c.chunk_start_offset + 1, "<Q",
                                             c.chunk_length + 100),
    "record length shorter": lambda d, c: _at(d, c.chunk_start_offset + 1, "<Q",
                                              c.chunk_length - HEADER - 20),
    "record length past the file": lambda d, c: _at(d, c.chunk_start_offset + 1, "<Q", 1 << 40),
    "uncompressed size 1 TiB": lambda d, c: _at(d, c.chunk_start_offset + UNCOMPRESSED, "<Q",
                                                1 << 40),
    "uncompressed size + 1": lambda d, c: _at(d, c.chunk_start_offset + UNCOMPRESSED, "<Q",
                                              c.uncompressed_size + 1),
    "data length + 1": lambda d, c: _at(d, c.chunk_start_offset + DATA_LENGTH, "<Q",
                                        c.compressed_size + 1),
    "opcode unknown": lambda d, c: _at(d, c.chunk_start_offset, "<B", 0x80),
}


@pytest.mark.parametrize("edit", list(EDITS))
def test_a_complete_file_with_a_damaged_chunk_is_damaged_not_truncated(
        three_seconds, tmp_path, edit):
    """The file has its summary and footer, so a chunk that does not fit is damage at its byte
    (the old reader took a bogus length for the cut of kill -9 and read half the file)."""
    _, data, chunks = three_seconds
    middle = chunks[len(chunks) // 2]
    damaged = bytearray(data)
    EDITS[edit](damaged, middle)
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(damaged))
    for tables in ((), ("/joint_setpoints",)):
        with pytest.raises(DamagedRecording) as raised:
            read_recording(path, tables=tables)
        assert raised.value.offset == middle.chunk_start_offset
        assert f"at byte {middle.chunk_start_offset}" in str(raised.value)


def test_a_cut_file_whose_last_chunk_header_disagrees_is_damaged(three_seconds, tmp_path):
    """Cut off (no footer), the last record may run past the end; but not with a length its
    own chunk header contradicts."""
    _, data, chunks = three_seconds
    middle = chunks[len(chunks) // 2]
    cut = bytearray(data[:middle.chunk_start_offset + middle.chunk_length // 2])
    path = tmp_path / "cut.mcap"
    path.write_bytes(bytes(cut))
    assert read_recording(path).truncated  # cut inside a chunk: truncated, as after kill -9
    _at(cut, middle.chunk_start_offset + 1, "<Q", middle.chunk_length * 3)
    path.write_bytes(bytes(cut))
    with pytest.raises(DamagedRecording) as raised:
        read_recording(path)
    assert raised.value.offset == middle.chunk_start_offset


@pytest.mark.parametrize("where", ["summary", "magic", "footer"])
def test_a_damaged_summary_or_footer_is_damaged(three_seconds, tmp_path, where):
    _, data, _ = three_seconds
    footer_at = len(data) - 8 - 29  # the footer record: opcode, length, 20 bytes; the magic
    (summary_start,) = struct.unpack_from("<Q", data, footer_at + HEADER)
    damaged = bytearray(data)
    if where == "summary":  # its CRC no longer matches
        damaged[summary_start + 20] ^= 0xFF
        offset = summary_start
    elif where == "magic":  # the footer is no longer the file's end
        damaged[-1] ^= 0xFF
        offset = footer_at
    else:  # a summary start beyond the footer
        _at(damaged, footer_at + HEADER, "<Q", len(data))
        offset = footer_at
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(damaged))
    with pytest.raises(DamagedRecording) as raised:
        read_recording(bad)
    assert raised.value.offset == offset


def test_the_counts_of_a_complete_file_agree(three_seconds):
    path, _, _ = three_seconds
    recording = read_recording(path)
    with open(path, "rb") as file:
        statistics = make_reader(file).get_summary().statistics
    assert recording.message_count == statistics.message_count == 300 + 2
    assert recording.closing == {"messages": 302, "dropped": 0, "closed": True}
