"""Over DDS, the node in its own process at 1 kHz with interpolator jerk_limited, recording:
a Cartesian line to its end and a second one canceled mid-way keep |jerk| <= max_jerk in the
stream, as `trajectory_server check` finds from the file (in this process and as a command),
and the line's setpoints stay on the commanded line."""

import numpy as np
from test_node_cartesian import line_goal
from test_node_jerk_recording import (MAX_JERK, PANDA, accepted_then_moving, checked_both_ways,
                                      recorded_run)

from trajectory_server.cartesian import tip_pose
from trajectory_server.check import JERK_RELATIVE_TOLERANCE
from trajectory_server.recording import read_recording


def test_a_jerk_limited_cartesian_line_and_its_cancel_keep_max_jerk(ros, tmp_path):
    path = tmp_path / "cartesian_jerk.mcap"
    offset = np.array([0.05, 0.0, -0.05])  # m
    line = {}

    def body(h):
        q0, _ = h.last_state()
        p0, quat0 = tip_pose(PANDA, q0)
        tag, final = h.send(line_goal(p0, quat0, offset, turn_deg=20.0), timeout=60)
        assert final["event"] == "succeeded", h.client.events(tag)
        h.spin(0.1)
        line["start"], line["p0"] = h.plan_start_ns(), p0
        line["end"] = line["start"] + round(float(h.accepted(tag)["duration"]) * 1e9)
        p1, quat1 = tip_pose(PANDA, h.last_state()[0])
        long_line = line_goal(p1, quat1, np.array([0.0, 0.25, 0.0]))  # ~1.3 s
        canceled = accepted_then_moving(h, long_line, seconds=0.4)
        assert h.cancel().success
        assert h.client.final_status(canceled, 10)["event"] == "canceled"
        assert h.spin_until(lambda: not h.last_state()[1].any(), 10)

    recorded_run(ros, path, body, interpolator="jerk_limited")
    report = checked_both_ways(path)
    assert [(g.interpolator, g.verdict) for g in report.goals] == [
        ("jerk_limited", "reached"), ("jerk_limited", "canceled")]
    checks = {c.name: c for c in report.checks if c.name.startswith("jerk")}
    assert set(checks) == {"jerk (velocity differences)", "jerk (position differences)"}
    assert all(c.passed and "jerk_limited goal(s): peak" in c.detail for c in checks.values())
    for key in ("velocity_jerk_checked", "position_jerk_checked"):
        peak = np.array(report.peaks[key])
        assert np.all(peak <= MAX_JERK * (1 + JERK_RELATIVE_TOLERANCE)), (key, peak)
        assert peak.max() > 0.1 * MAX_JERK.max(), (key, peak)  # the motion did use jerk
    # The first line's setpoints lie on the commanded line (within the IK's 1e-4 m).
    setpoints = [m.message for m in read_recording(path).on("/joint_setpoints")]
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in setpoints])
    first = [m for m, s in zip(setpoints, stamps) if line["start"] <= s <= line["end"]]
    assert len(first) > 300  # ~0.5 s at 1 kHz
    tips = np.array([tip_pose(PANDA, m.position)[0] for m in first])
    along = np.clip((tips - line["p0"]) @ offset / (offset @ offset), 0.0, 1.0)
    off_line = np.linalg.norm(tips - line["p0"] - along[:, None] * offset, axis=1)
    assert off_line.max() < 1e-4 and along.max() > 0.99, (off_line.max(), along.max())
