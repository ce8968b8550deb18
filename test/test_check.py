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
from trajectory_server.jerk import brake as jerk_brake
from trajectory_server.recording import Recorder, read_recording

NODE = "/cell/arm"  # a namespaced node: topics are matched by suffix
JOINTS = ["j1", "j2", "j3"]
MAX_VELOCITY = np.array([2.0, 1.5, 2.5])       # rad/s
MAX_ACCELERATION = np.array([10.0, 8.0, 12.0])  # rad/s^2
MAX_JERK = np.array([200.0, 150.0, 250.0])      # rad/s^3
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
        state), "canceled" or "aborted" (brake: jerk-limited after a jerk_limited goal, else
        at max_acceleration)."""
        self.goal_id += 1
        knots = np.array([self.q, target])
        moving = np.any(self.qd != 0)
        jerk_limited = method == "jerk_limited"
        trajectory = plan(knots, times, method=method,
                          max_velocity=MAX_VELOCITY * limit_scale,
                          max_acceleration=MAX_ACCELERATION * limit_scale,
                          start_velocity=self.qd if moving else None,
                          start_acceleration=self.qdd if moving and method in (
                              "quintic", "jerk_limited") else None,
                          max_jerk=MAX_JERK * limit_scale if jerk_limited else None)
        start_k = self.k
        self.status("accepted", self.goal_id, interpolator=method,
                    duration=f"{trajectory.duration:.9g}", time_scale="1",
                    start=f"{tick_ns(start_k) / 1e9:.9f}")
        self.planned(trajectory, start_k)
        if run_for is None:
            self.stream(trajectory, trajectory.duration)
            self.status("succeeded", self.goal_id)
            return
        self.stream(trajectory, run_for, include_end=False)
        if then == "preempted":
            self.status("preempted", self.goal_id, level=1)
            return
        self.status(then, self.goal_id, level=1 if then == "canceled" else 2)
        brake = jerk_brake(self.q, self.qd, self.qdd, MAX_ACCELERATION, MAX_JERK) \
            if jerk_limited else stop(self.q, self.qd, MAX_ACCELERATION)
        self.stream(brake, brake.duration)

    def stream(self, trajectory, seconds, include_end=True):
        """Setpoints of `trajectory` from the next tick on: up to `seconds` (the first tick at
        or after it included, then at rest there), or before it (the state there kept, for
        the motion that continues from it)."""
        start_k = self.k
        while True:
            t = (tick_ns(self.k) - tick_ns(start_k)) * 1e-9
            q, qd, qdd = (x[0] for x in trajectory.sample([t]))
            if not include_end and t >= seconds:
                self.q, self.qd, self.qdd = q, qd, qdd
                return
            self.setpoint(q, qd)
            if t >= seconds:
                self.q, self.qd, self.qdd = q, np.zeros(3), np.zeros(3)
                return

    def profile(self, sample, seconds, interpolator):
        """A goal streamed from sample(t) -> (q, qd) at t = 0 .. `seconds` on the grid (not a
        plan of ours: a known function), ending the recording where it ends."""
        self.goal_id += 1
        self.status("accepted", self.goal_id, interpolator=interpolator,
                    duration=f"{seconds:.9g}", time_scale="1",
                    start=f"{tick_ns(self.k) / 1e9:.9f}")
        msg = JointTrajectory(joint_names=JOINTS)
        msg.header.stamp = stamp(tick_ns(self.k))
        for t in (0.0, seconds):
            ns = round(t * 1e9)
            msg.points.append(JointTrajectoryPoint(
                positions=sample(t)[0].tolist(),
                time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)))
        self.events.append(("/planned_trajectory", msg, tick_ns(self.k) - 1_000_000))
        for k in range(round(seconds * RATE) + 1):
            self.setpoint(*sample(k / RATE))
        self.status("succeeded", self.goal_id)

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
    assert failed == {"goals reached, preempted, canceled or aborted"}
    assert "not reached" in out and "j3" in out


def test_goal_without_final_status(tmp_path, capsys):
    run = clean_run()
    run.events = [e for e in run.events
                  if not (e[0] == "/status" and e[1].message == "succeeded")]
    failed, out = failed_checks(run.write(tmp_path / "silent.mcap"), capsys)
    assert failed == {"goals reached, preempted, canceled or aborted"}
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
    assert report.to_dict()["peaks"] == check(clean).to_dict()["peaks"]  # nan: None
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


@pytest.mark.parametrize("in_order", [True, False])
def test_segments_give_the_report_of_one_pass(tmp_path, monkeypatch, in_order):
    """The motion checks run MOTION_SEGMENT pairs at a time: counts, the worst sample, peaks
    and notes come out as over all pairs at once, whatever the segment size; with every stamp
    in order (slices) and with two swapped (gathers of the pairs with time between)."""
    run = clean_run()
    indices = run.setpoint_events()
    for k, joint, jump in ((10, 1, 0.05), (11, 0, 0.02), (200, 2, 0.08), (201, 2, 0.08)):
        run.events[indices[k]][1].position[joint] += jump
    if not in_order:
        run.events[indices[12]], run.events[indices[13]] = run.events[indices[13]], \
            run.events[indices[12]]
    run.goal(START, method="linear")
    run.goal(START + [0.3, 0.2, 0.1], method="jerk_limited")
    run.events[run.setpoint_events()[-20]][1].position[0] += 1e-4  # inside the jerk_limited goal
    path = run.write(tmp_path / "faults.mcap", max_jerk=MAX_JERK.tolist())
    one_pass = check(path, {"max_acceleration": 9.0}).to_dict()
    assert {c["name"] for c in one_pass["checks"] if not c["passed"]} >= {
        "position continuity", "velocity (position differences)",
        "acceleration (velocity differences)", "acceleration (position differences)",
        "jerk (position differences)"}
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


# --- jerk ----------------------------------------------------------------------------------------

CUBIC = np.array([[0.0, -0.5, 0.3], [0.1, 0.0, -0.2], [0.2, 1.0, -0.5], [0.5, -0.8, 0.3]])
"""q(t) = CUBIC[0] + CUBIC[1] t + CUBIC[2] t^2 + CUBIC[3] t^3 per joint (rad, t in s), within
the limits over 1 s: its jerk is 6 CUBIC[3] exactly."""


def cubic(t):
    powers = t ** np.arange(4)
    return powers @ CUBIC, np.array([0.0, 1.0, 2 * t, 3 * t * t]) @ CUBIC


def jerk_run(path, sample, interpolator="jerk_limited", seconds=1.0, **parameters):
    run = Run()
    run.profile(sample, seconds, interpolator)
    return run.write(path, **parameters)


def jerk_checks(report):
    return {c.name: c for c in report.checks if c.name.startswith("jerk")}


def test_the_jerk_of_a_cubic_is_6_a3_from_velocities_and_from_positions(tmp_path, capsys):
    exact = 6 * np.abs(CUBIC[3])
    path = jerk_run(tmp_path / "cubic.mcap", cubic, max_jerk=(exact * 1.005).tolist())
    report = check(path)
    assert report.passed, report.format()
    for key in ("velocity_jerk", "position_jerk", "velocity_jerk_checked",
                "position_jerk_checked"):
        np.testing.assert_allclose(report.peaks[key], exact, rtol=1e-7)
    assert set(jerk_checks(report)) == {"jerk (velocity differences)",
                                        "jerk (position differences)"}
    assert "inside 1 jerk_limited goal(s): peak 4.8 rad/s^3 (j2)" in \
        jerk_checks(report)["jerk (velocity differences)"].detail
    assert main([str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(data["peaks"]["position_jerk"], exact, rtol=1e-7)
    assert data["limits"]["max_jerk"] == pytest.approx((exact * 1.005).tolist())


def test_a_jerk_above_max_jerk_fails_inside_jerk_limited_goals_only(tmp_path, capsys):
    """max_jerk 2 % under the cubic's exact jerk on j2: beyond the 1 % allowed."""
    exact = 6 * np.abs(CUBIC[3])
    low = (exact * [1.5, 1 / 1.02, 1.5]).tolist()
    path = jerk_run(tmp_path / "jerky.mcap", cubic, max_jerk=low)
    failed, out = failed_checks(path, capsys)
    assert failed == {"jerk (velocity differences)", "jerk (position differences)"}
    assert "j2" in jerk_checks(check(path))["jerk (position differences)"].detail
    assert check(path, {"max_jerk": exact[1] * 1.009}).passed  # within 1 %
    assert main([str(path), "--max-jerk", "6,5,6"]) == 0
    assert main([str(path), "--max-jerk", "6,4,6"]) == 1
    capsys.readouterr()
    # the same motion in a quintic goal: its jerk is reported, not checked
    quintic = check(jerk_run(tmp_path / "quintic.mcap", cubic, "quintic", max_jerk=low))
    assert quintic.passed, quintic.format()
    np.testing.assert_allclose(quintic.peaks["position_jerk"], exact, rtol=1e-7)
    assert np.isnan(quintic.peaks["position_jerk_checked"]).all()
    assert any("no jerk_limited goal" in note for note in quintic.notes)
    # a recording without max_jerk (made before the node had it): reported, not checked
    unlimited = check(jerk_run(tmp_path / "old.mcap", cubic))
    assert unlimited.passed and not jerk_checks(unlimited)
    assert any("no max_jerk recorded" in note for note in unlimited.notes)


def bang_bang(jerk, switches):
    """sample(t) -> (q, qd) of a motion from rest at 0 whose jerk is +jerk, -jerk, +jerk, ...
    (J,) rad/s^3, switching sign at `switches` (s): a piecewise cubic, continuous in position,
    velocity and acceleration, integrated phase by phase in closed form."""
    states, sign, begin = [], 1.0, 0.0
    q, v, a = START.copy(), np.zeros(3), np.zeros(3)
    for end in [*switches, np.inf]:
        states.append((begin, q, v, a, sign * jerk))
        tau = end - begin
        if np.isfinite(tau):
            j = sign * jerk
            q, v, a = (q + v * tau + a * tau ** 2 / 2 + j * tau ** 3 / 6,
                       v + a * tau + j * tau ** 2 / 2, a + j * tau)
        sign, begin = -sign, end

    def sample(t):
        begin, q, v, a, j = next(s for s in reversed(states) if s[0] <= t)
        tau = t - begin
        return (q + v * tau + a * tau ** 2 / 2 + j * tau ** 3 / 6,
                v + a * tau + j * tau ** 2 / 2)
    return sample


def test_a_jerk_switch_between_the_ticks_shows_no_more_than_the_limit(tmp_path):
    """+J, -J, +J with switches off the grid: a step of 2 J between two constant-jerk phases;
    the differences across it are weighted means of the jerk, so they stay within J (they are
    J exactly inside a phase)."""
    jerk = np.array([50.0, 40.0, 60.0])
    sample = bang_bang(jerk, [0.1234, 0.3701])
    path = jerk_run(tmp_path / "bang.mcap", sample, seconds=0.5, max_jerk=jerk.tolist())
    report = check(path)
    assert report.passed, report.format()
    for key in ("velocity_jerk", "position_jerk"):
        peak = np.array(report.peaks[key])
        assert np.all(peak <= jerk * (1 + 1e-9)) and np.all(peak >= jerk * (1 - 1e-7))
    # and the smeared differences are there: between -J and J, not only +-J
    _, qd = np.array([sample(k / RATE) for k in range(51)]).transpose(1, 0, 2)
    second = np.diff(qd, n=2, axis=0) * RATE ** 2
    assert np.any(np.abs(second[:, 0]) < 0.9 * jerk[0])


def test_jerk_limited_goals_preempted_and_canceled_keep_max_jerk(tmp_path):
    """Goals of our own jerk_limited planner: one preempted mid-motion by another (from its
    moving state, acceleration included), a cancel with the jerk-limited brake, an abort.
    Between two jerk_limited goals the switch is checked; a quintic goal is not."""
    run = Run()
    run.hold(0.2)
    run.goal(START + [0.8, -0.4, 0.5], method="jerk_limited", run_for=0.4, then="preempted")
    run.goal(START + [-0.3, 0.2, 0.1], method="jerk_limited")
    run.goal(START + [0.5, 0.5, 0.5], method="jerk_limited", run_for=0.3, then="canceled")
    run.goal(START, method="jerk_limited", run_for=0.35, then="aborted")
    run.goal(START + [0.1, 0.1, 0.1])  # quintic
    run.hold(0.2)
    path = run.write(tmp_path / "jerk.mcap", max_jerk=MAX_JERK.tolist())
    report = check(path)
    assert report.passed, report.format()
    assert [g.verdict for g in report.goals] == ["preempted", "reached", "canceled", "aborted",
                                                 "reached"]
    assert "1 aborted" in report.checks[-1].detail
    for key in ("velocity_jerk_checked", "position_jerk_checked"):
        peak = np.array(report.peaks[key])
        assert np.all(peak <= MAX_JERK * (1 + 1e-9)) and np.all(peak > 0.9 * MAX_JERK)
    # a brake at max_acceleration after a jerk_limited goal steps the acceleration: caught
    stepped = Run()
    stepped.hold(0.2)
    stepped.goal(START + [0.5, 0.5, 0.5], method="jerk_limited", run_for=0.3, then="preempted")
    brake = stop(stepped.q, stepped.qd, MAX_ACCELERATION)
    stepped.stream(brake, brake.duration)
    stepped.hold(0.2)
    report = check(stepped.write(tmp_path / "stepped.mcap", max_jerk=MAX_JERK.tolist()))
    assert {c.name for c in report.checks if not c.passed} == {
        "jerk (velocity differences)", "jerk (position differences)"}


def test_the_plots_jerk_panel_takes_the_velocities_second_differences():
    from trajectory_server.plotting import second_differences
    t = np.arange(101) / RATE
    t[50:] += 0.0037  # a longer step: the divided difference is exact for any spacing
    qd = np.array([cubic(x)[1] for x in t])
    jerk = second_differences(qd, t)
    assert np.isnan(jerk[[0, -1]]).all()
    np.testing.assert_allclose(jerk[1:-1], np.broadcast_to(6 * CUBIC[3], (99, 3)), rtol=1e-8)


@pytest.mark.parametrize("value", ["fast", [1.0, "x", 2.0], {"a": 1}, [1.0, math.nan, 2.0]])
def test_a_recorded_limit_that_is_no_number_cannot_be_checked(tmp_path, capsys, value):
    path = jerk_run(tmp_path / "odd.mcap", cubic, max_jerk=value)
    assert main([str(path)]) == 2
    err = capsys.readouterr().err
    assert "max_jerk" in err and "Traceback" not in err


def test_setpoints_of_another_type_cannot_be_checked(tmp_path, capsys):
    with Recorder(tmp_path / "odd.mcap", {}) as recorder:
        recorder.add_topic("/x/joint_setpoints", DiagnosticStatus, QoSProfile(depth=10))
        recorder.write("/x/joint_setpoints", DiagnosticStatus(name="x"), 1, 1)
    assert main([str(tmp_path / "odd.mcap")]) == 2
    err = capsys.readouterr().err
    assert "diagnostic_msgs/msg/DiagnosticStatus, not sensor_msgs/msg/JointState" in err
    assert "Traceback" not in err
