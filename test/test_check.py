"""`trajectory_server check` on synthetic runs built as the node builds them: setpoints sampled
from the project's own planner on the grid epoch + k/rate, statuses and planned trajectories
around each goal, written with the Recorder at made-up times. A clean run passes; each crafted
fault is caught and named."""

import io
import json
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

import trajectory_server.check as check_module
from trajectory_server.check import SETPOINTS, _Setpoints, check, main
from trajectory_server.interpolation import plan, stop
from trajectory_server.recording import Recorder, read_recording

NODE = "/cell/arm"  # a namespaced node: topics are matched by suffix
JOINTS = ["j1", "j2", "j3"]
MAX_VELOCITY = np.array([2.0, 1.5, 2.5])       # rad/s
MAX_ACCELERATION = np.array([10.0, 8.0, 12.0])  # rad/s^2
RATE = 100.0                                    # Hz
EPOCH_NS = 1_700_000_000_123_456_789            # the stream's tick 0, on the ROS clock
START = np.array([0.0, -0.5, 0.3])              # rad


def stamp(ns):
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def tick_ns(k):
    return EPOCH_NS + round(k * 1e9 / RATE)


class Run:
    """A node run in memory: `events` are (topic suffix, message, log time ns) in publish
    order; `setpoints` the indices of the setpoint events, for tests to tamper with."""

    def __init__(self):
        self.events = []
        self.k = 0
        self.q, self.qd, self.qdd = START.copy(), np.zeros(3), np.zeros(3)
        self.goal_id = 0

    def setpoint(self, q, qd):
        msg = JointState(name=JOINTS, position=[float(x) for x in q],
                         velocity=[float(x) for x in qd])
        msg.header.stamp = stamp(tick_ns(self.k))
        self.events.append(("/joint_setpoints", msg, tick_ns(self.k) + 150_000))
        self.k += 1

    def status(self, event, goal_id, level=0, **values):
        values = {"event": event, "goal_id": str(goal_id), "client_tag": f"tag{goal_id}",
                  **values}
        msg = DiagnosticStatus(level=bytes([level]), name=NODE, message=event,
                               values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
        self.events.append(("/status", msg, tick_ns(self.k) - 2_000_000))

    def hold(self, seconds):
        for _ in range(round(seconds * RATE)):
            self.setpoint(self.q, np.zeros(3))
        self.qd, self.qdd = np.zeros(3), np.zeros(3)

    def goal(self, target, method="quintic", times=None, limit_scale=1.0, run_for=None,
             then="succeeded"):
        """Accept a goal to `target` at the next tick and stream it: to its end (succeeded),
        or for `run_for` seconds, then `then` = "preempted" (the next goal continues from the
        state) or "canceled" (brake at max_acceleration)."""
        self.goal_id += 1
        knots = np.array([self.q, target])
        moving = np.any(self.qd != 0)
        trajectory = plan(knots, times, method=method,
                          max_velocity=MAX_VELOCITY * limit_scale,
                          max_acceleration=MAX_ACCELERATION * limit_scale,
                          start_velocity=self.qd if moving else None,
                          start_acceleration=self.qdd if moving and method == "quintic"
                          else None)
        start_k = self.k
        self.status("accepted", self.goal_id, interpolator=method,
                    duration=f"{trajectory.duration:.9g}", time_scale="1",
                    start=f"{tick_ns(start_k) / 1e9:.9f}")
        self.planned(trajectory, start_k)
        end = trajectory.duration if run_for is None else run_for
        while True:
            t = (tick_ns(self.k) - tick_ns(start_k)) * 1e-9
            q, qd, qdd = (x[0] for x in trajectory.sample([t]))
            if run_for is not None and t >= run_for:
                self.q, self.qd, self.qdd = q, qd, qdd
                break
            self.setpoint(q, qd)
            if t >= end:
                self.q, self.qd, self.qdd = q, np.zeros(3), np.zeros(3)
                self.status("succeeded", self.goal_id)
                return
        if then == "canceled":
            self.status("canceled", self.goal_id, level=1)
            brake = stop(self.q, self.qd, MAX_ACCELERATION)
            brake_k = self.k
            while True:
                t = (tick_ns(self.k) - tick_ns(brake_k)) * 1e-9
                q, qd, _ = (x[0] for x in brake.sample([t]))
                self.setpoint(q, qd)
                if t >= brake.duration:
                    break
            self.q, self.qd, self.qdd = q, np.zeros(3), np.zeros(3)
        else:
            self.status("preempted", self.goal_id, level=1)

    def planned(self, trajectory, start_k):
        msg = JointTrajectory(joint_names=JOINTS)
        msg.header.stamp = stamp(tick_ns(start_k))
        for t in sorted({0.0, *np.unique(trajectory.knot_times).tolist()}):
            q, qd, qdd = (x[0] for x in trajectory.sample([t]))
            ns = round(t * 1e9)
            msg.points.append(JointTrajectoryPoint(
                positions=q.tolist(), velocities=qd.tolist(), accelerations=qdd.tolist(),
                time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
        self.events.append(("/planned_trajectory", msg, tick_ns(self.k) - 1_000_000))

    def setpoint_events(self):
        return [i for i, e in enumerate(self.events) if e[0] == "/joint_setpoints"]

    def write(self, path, **parameters):
        values = {"robot": "test_arm", "joint_names": JOINTS, "rate_hz": RATE,
                  "interpolator": "quintic", "max_velocity": MAX_VELOCITY.tolist(),
                  "max_acceleration": MAX_ACCELERATION.tolist(), "velocity_scaling": 1.0,
                  "acceleration_scaling": 1.0, "goal_position_tolerance": 0.001}
        values.update(parameters)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        with Recorder(path, values) as recorder:
            recorder.add_topic(NODE + "/joint_setpoints", JointState, reliable)
            recorder.add_topic(NODE + "/status", DiagnosticStatus, reliable)
            recorder.add_topic(NODE + "/planned_trajectory", JointTrajectory, latched)
            for suffix, msg, log_ns in self.events:
                recorder.write(NODE + suffix, msg, log_ns, log_ns - 50_000)
        return path


def clean_run():
    """Hold, four kinds of goals (one preempted mid-motion, one canceled), hold."""
    run = Run()
    run.hold(0.3)
    run.goal(START + [0.8, -0.4, 0.5])                                  # quintic, from limits
    run.hold(0.2)
    run.goal(START + [0.2, 0.1, -0.3], method="lspb", times=[0.0, 1.5])
    run.goal(START + [-0.6, 0.3, 0.2], run_for=0.25, then="preempted")  # preempted by the next
    run.goal(START + [-0.9, 0.5, 0.4], method="cubic")
    run.hold(0.2)
    run.goal(START + [0.5, 0.5, 0.5], run_for=0.3, then="canceled")
    run.hold(0.3)
    return run


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    return clean_run().write(tmp_path_factory.mktemp("check") / "clean.mcap")


def test_clean_run_passes(clean, capsys):
    report = check(clean)
    assert report.passed, report.format()
    assert [g.verdict for g in report.goals] == ["reached", "reached", "preempted", "reached",
                                                 "canceled"]
    assert report.rate["missed_ticks"] == 0
    assert report.rate["mean_hz"] == pytest.approx(RATE, rel=1e-9)
    # the limits are used, not idle: the first goal is timed from them
    assert max(report.peaks["velocity"]) > 0.5 * MAX_VELOCITY.min()
    assert main([str(clean)]) == 0
    out = capsys.readouterr().out
    assert out.rstrip().endswith("PASS")
    assert "j1" in out and "reached" in out and "preempted" in out


def test_json_output(clean, capsys):
    assert main([str(clean), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["verdict"] == "PASS" and data["passed"] is True
    assert data["joints"] == JOINTS
    assert data["limits"]["max_velocity"] == MAX_VELOCITY.tolist()
    assert len(data["goals"]) == 5 and all(c["passed"] for c in data["checks"])


def test_linear_goal_passes_with_a_note(tmp_path):
    run = Run()
    run.hold(0.2)
    run.goal(START + [0.4, 0.2, -0.2], method="linear")
    run.hold(0.2)
    report = check(run.write(tmp_path / "linear.mcap"))
    assert report.passed, report.format()
    assert any("linear" in note for note in report.notes)


def failed_checks(path, capsys, *options):
    assert main([str(path), *options]) == 1
    out = capsys.readouterr().out
    assert out.rstrip().endswith("FAIL")
    return {c.name for c in check(path).checks if not c.passed}, out


def test_position_jump(tmp_path, capsys):
    run = clean_run()
    _, msg, _ = run.events[run.setpoint_events()[10]]  # in the first hold
    msg.position[1] += 0.05
    failed, out = failed_checks(run.write(tmp_path / "jump.mcap"), capsys)
    assert "position continuity" in failed
    assert "j2" in out


@pytest.mark.parametrize("field, value", [("position", math.nan), ("velocity", math.inf)])
def test_a_value_that_is_not_finite(tmp_path, capsys, field, value):
    run = clean_run()
    _, msg, _ = run.events[run.setpoint_events()[10]]
    getattr(msg, field)[2] = value
    failed, out = failed_checks(run.write(tmp_path / "nan.mcap"), capsys)
    assert "setpoint values finite" in failed
    assert "j3" in out and "1 setpoints with NaN or Inf" in out


def test_velocity_breach(tmp_path, capsys):
    run = Run()
    run.hold(0.2)
    run.goal(START + [1.5, -1.2, 1.5], limit_scale=1.3)  # planned with 30 % more than recorded
    run.hold(0.2)
    failed, _ = failed_checks(run.write(tmp_path / "fast.mcap"), capsys)
    assert {"velocity (recorded)", "velocity (position differences)"} <= failed


def test_acceleration_breach(tmp_path, capsys):
    run = Run()
    run.hold(0.2)
    run.goal(START + [0.05, 0.0, 0.0], limit_scale=3.0)  # short: limited by acceleration only
    run.hold(0.2)
    failed, _ = failed_checks(run.write(tmp_path / "jerky.mcap"), capsys)
    assert {"acceleration (velocity differences)", "acceleration (position differences)"} \
        <= failed
    assert not failed & {"velocity (recorded)", "position continuity"}


def test_acceleration_override_catches_what_the_recording_allows(clean, capsys):
    assert main([str(clean), "--max-acceleration", "1.0"]) == 1
    assert "acceleration" in capsys.readouterr().out


def test_gap(tmp_path, capsys):
    run = clean_run()
    drop = set(run.setpoint_events()[5:11])  # 6 ticks in the first hold
    run.events = [e for i, e in enumerate(run.events) if i not in drop]
    failed, out = failed_checks(run.write(tmp_path / "gap.mcap"), capsys)
    assert failed == {"no missed ticks"}
    assert "6 missed ticks" in out
    assert check(tmp_path / "gap.mcap").rate["gaps"][0]["missed_ticks"] == 6


@pytest.mark.parametrize("window, machine_ticks", [
    ((tick_ns(4) + 3_000_000, tick_ns(11) - 2_000_000), 6),  # over the whole gap
    ((tick_ns(7) + 1_000_000, tick_ns(8) + 1_000_000), 3),   # widened by a period: ticks 7-9
    ((tick_ns(100), tick_ns(120)), 0),                       # elsewhere
])
def test_ticks_missed_while_the_machine_stalled_are_not_counted(tmp_path, window, machine_ticks):
    run = clean_run()
    drop = set(run.setpoint_events()[5:11])  # ticks 5-10
    run.events = [e for i, e in enumerate(run.events) if i not in drop]
    path = run.write(tmp_path / "gap.mcap")
    for allowed in range(max(0, 5 - machine_ticks), 7 - machine_ticks):  # one short, enough
        report = check(path, {"machine_stalls": [window], "max_missed_ticks": allowed})
        rate_check = next(c for c in report.checks if "missed ticks" in c.name)
        assert report.rate["missed_ticks"] == 6
        assert report.rate["machine_stall_ticks"] == machine_ticks
        assert rate_check.passed == (allowed == 6 - machine_ticks)
        assert f"{machine_ticks} of them while the machine stalled" in rate_check.detail


def test_goal_not_reached(tmp_path, capsys):
    run = clean_run()
    plan_msg = next(e[1] for e in run.events if e[0] == "/planned_trajectory")
    plan_msg.points[-1].positions[2] += 0.01  # the plan says 10 mrad further than streamed
    failed, out = failed_checks(run.write(tmp_path / "short.mcap"), capsys)
    assert failed == {"goals reached, preempted or canceled"}
    assert "not reached" in out and "j3" in out


def test_goal_without_final_status(tmp_path, capsys):
    run = clean_run()
    run.events = [e for e in run.events
                  if not (e[0] == "/status" and e[1].message == "succeeded")]
    failed, out = failed_checks(run.write(tmp_path / "silent.mcap"), capsys)
    assert failed == {"goals reached, preempted or canceled"}
    assert "no final status" in out


def test_stamps_out_of_order(tmp_path, capsys):
    run = clean_run()
    indices = run.setpoint_events()
    a, b = indices[12], indices[13]
    run.events[a], run.events[b] = run.events[b], run.events[a]
    failed, _ = failed_checks(run.write(tmp_path / "swapped.mcap"), capsys)
    assert "setpoint stamps strictly increasing" in failed


def test_truncated_clean_file_passes(clean, tmp_path, capsys):
    data = clean.read_bytes()
    chunks = make_reader(io.BytesIO(data)).get_summary().chunk_indexes
    middle = chunks[len(chunks) * 2 // 3]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:middle.chunk_start_offset + middle.chunk_length // 2])
    report = check(cut)
    assert report.truncated and report.passed, report.format()
    assert 0 < report.setpoint_count < check(clean).setpoint_count
    assert main([str(cut)]) == 0
    out = capsys.readouterr().out
    assert "TRUNCATED" in out.splitlines()[1]


def test_not_mcap(tmp_path, capsys):
    text = tmp_path / "notes.mcap"
    text.write_text("these are not the setpoints you are looking for\n")
    assert main([str(text)]) == 2
    captured = capsys.readouterr()
    assert "not an MCAP file" in captured.err and "Traceback" not in captured.err
    assert main([str(tmp_path / "missing.mcap")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_recording_without_setpoints(tmp_path, capsys):
    with Recorder(tmp_path / "empty.mcap", {}) as recorder:
        recorder.add_topic("/x/status", DiagnosticStatus, QoSProfile(depth=10))
    assert main([str(tmp_path / "empty.mcap")]) == 2
    assert "no setpoints" in capsys.readouterr().err


def test_setpoints_of_another_layout_are_decoded_one_by_one(clean, tmp_path):
    run = clean_run()
    _, msg, _ = run.events[run.setpoint_events()[40]]
    msg.header.frame_id = "base"  # one setpoint longer than the rest
    report = check(run.write(tmp_path / "frames.mcap"))
    assert report.passed, report.format()
    assert report.peaks == check(clean).peaks
    assert report.setpoint_count == check(clean).setpoint_count


def test_per_joint_overrides(clean, capsys):
    assert main([str(clean), "--max-velocity", "2.0,1.5,2.5", "--position-tolerance", "0"]) == 0
    assert main([str(clean), "--max-velocity", "2.0,0.9,2.5"]) == 1
    assert "velocity (recorded)" in capsys.readouterr().out
    assert main([str(clean), "--max-velocity", "1,2"]) == 2
    assert "3 joints" in capsys.readouterr().err


@pytest.mark.parametrize("frame_id", ["", "base_link"])
@pytest.mark.parametrize("cut", [False, True])
def test_setpoint_arrays_are_the_values_written(tmp_path, frame_id, cut):
    """Block by block (statuses and plans split the setpoints into many blocks), and message
    by message when setpoint 40 has another layout; in columns the summary's count reserves,
    or (a cut file has no summary) that grow as they fill."""
    run = clean_run()
    written = [run.events[i] for i in run.setpoint_events()]
    written[40][1].header.frame_id = frame_id
    path = run.write(tmp_path / "run.mcap")
    if cut:
        data = path.read_bytes()
        last = make_reader(io.BytesIO(data)).get_summary().chunk_indexes[-1]
        path.write_bytes(data[:last.chunk_start_offset + 10])
    table = read_recording(path, tables=(SETPOINTS,)).tables[SETPOINTS]
    assert len(table.blocks) > 10
    assert len({block.data.shape[1] for block in table.blocks}) == (2 if frame_id else 1)
    setpoints = _Setpoints()
    read_recording(path, tables={SETPOINTS: setpoints})
    stamps, log_times, q, qd = setpoints.columns()
    assert setpoints.joints == JOINTS and len(stamps) == len(table)
    assert setpoints.capacity == len(written) if not cut else 0 < len(table) < len(written)
    written = written[:len(table)]
    assert stamps.tolist() == [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                               for _, m, _ in written]
    assert log_times.tolist() == [log for _, _, log in written]
    assert q.tolist() == [list(m.position) for _, m, _ in written]
    assert qd.tolist() == [list(m.velocity) for _, m, _ in written]


def test_segments_give_the_report_of_one_pass(tmp_path, monkeypatch):
    """The motion checks run MOTION_SEGMENT pairs at a time: counts, the worst sample, peaks
    and notes come out as over all pairs at once, whatever the segment size."""
    run = clean_run()
    indices = run.setpoint_events()
    for k, joint, jump in ((10, 1, 0.05), (11, 0, 0.02), (200, 2, 0.08), (201, 2, 0.08)):
        run.events[indices[k]][1].position[joint] += jump
    run.events[indices[12]], run.events[indices[13]] = run.events[indices[13]], \
        run.events[indices[12]]
    run.goal(START, method="linear")
    path = run.write(tmp_path / "faults.mcap")
    one_pass = check(path, {"max_acceleration": 9.0}).to_dict()
    assert {c["name"] for c in one_pass["checks"] if not c["passed"]} >= {
        "position continuity", "velocity (position differences)",
        "acceleration (velocity differences)", "acceleration (position differences)"}
    for size in (1, 2, 3, 7, 50):
        monkeypatch.setattr(check_module, "MOTION_SEGMENT", size)
        assert check(path, {"max_acceleration": 9.0}).to_dict() == one_pass


def middle_chunk(data):
    chunks = make_reader(io.BytesIO(data)).get_summary().chunk_indexes
    return chunks[len(chunks) // 2]


@pytest.mark.parametrize("field, offset, value", [
    ("record length", 1, lambda c: c.chunk_length * 2),  # the old check: "truncated", PASS
    ("uncompressed size", 9 + 16, lambda c: 1 << 40)])   # the old check: PASS, no remark
def test_a_complete_file_with_a_damaged_chunk_cannot_be_checked(clean, tmp_path, capsys,
                                                                 field, offset, value):
    data = bytearray(clean.read_bytes())
    chunk = middle_chunk(bytes(data))
    at = chunk.chunk_start_offset + offset
    data[at:at + 8] = value(chunk).to_bytes(8, "little")
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    assert main([str(damaged)]) == 2
    err = capsys.readouterr().err
    assert "damaged" in err and f"at byte {chunk.chunk_start_offset}" in err
    assert "Traceback" not in err and "TRUNCATED" not in err


def test_messages_the_recorder_dropped_fail_the_check(clean, tmp_path, capsys):
    """The closing record says 3 messages were dropped (its "0" edited: a record outside the
    chunks, so nothing else changes): the run is not all in the file, a violation."""
    data = clean.read_bytes()
    zero = b"\x07\x00\x00\x00dropped\x01\x00\x00\x000"
    assert data.count(zero) == 1
    edited = tmp_path / "dropped.mcap"
    edited.write_bytes(data.replace(zero, zero[:-1] + b"3"))
    report = check(edited)
    assert report.passed is False and [c.name for c in report.checks if not c.passed] == [
        "no messages dropped by the recorder"]
    assert "3 of" in report.checks[0].detail
    assert main([str(edited)]) == 1
    assert [c for c in check(clean).checks if c.name.startswith("no messages dropped")][0].passed
