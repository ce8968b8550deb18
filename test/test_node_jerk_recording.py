"""Over DDS, the node in its own process at 1 kHz, recording: jerk_limited goals preempted
mid-motion and canceled keep |jerk| <= max_jerk in the stream, as `check` finds from the file
(in this process and through the command); a quintic goal's jerk above it is reported, not a
failure. At 1 kHz an acceleration step (a brake at max_acceleration, 15 rad/s^2 on the panda's
joint 1) shows as ~15,000 rad/s^3 in the differences, twice the panda's 7,500: the check can
tell a jerk-limited stream from one that is not."""

import json
import subprocess
import sys

import numpy as np
from conftest import Harness, start_server, stop_server

from trajectory_server.check import JERK_RELATIVE_TOLERANCE, check
from trajectory_server.recording import read_recording
from trajectory_server.robot import load_robot

PANDA = load_robot("panda")
MAX_JERK = PANDA.max_jerk  # rad/s^3, the node's default: Franka's 7,500 per joint
J1, J2, J3 = PANDA.joint_names[:3]
NO_TICK_LIMIT = {"max_missed_ticks": 10**6}  # this VM's stalls are not the point here


def recorded_run(ros, path, body, **parameters):
    """A recording node at 1 kHz; body(harness) sends the goals; then SIGINT (the file closes
    complete). The node's output."""
    process = start_server(record=True, record_path=str(path), rate_hz=1000.0, **parameters)
    h = Harness(ros)
    try:
        h.wait_ready()
        body(h)
        h.spin(0.3)
    finally:
        h.destroy()
        output = stop_server(process)
    assert not read_recording(path).truncated, output[-3000:]
    return output


def accepted_then_moving(h, goal, seconds=0.4):
    """Publish `goal`, wait for it to be accepted, then `seconds` into its motion: its tag."""
    tag = h.client.publish(goal)
    assert h.accepted(tag, 30)["event"] == "accepted", h.client.events(tag)
    h.spin(seconds)
    return tag


def checked_both_ways(path):
    """check() in this process and `trajectory_server check --json` as a command: both pass;
    the in-process report."""
    report = check(path, NO_TICK_LIMIT)
    assert report.passed, report.format()
    result = subprocess.run([sys.executable, "-m", "trajectory_server", "check", str(path),
                             "--max-missed-ticks", str(10**6), "--json"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    data = json.loads(result.stdout)
    assert data["verdict"] == "PASS"
    assert data["peaks"] == report.to_dict()["peaks"]
    return report


def assert_jerk_limited(report, moving):
    """The jerk checks ran inside the jerk_limited goals and passed; their peaks are within
    max_jerk (and its 1 %), and on the `moving` joints high enough to show the limit was used."""
    checks = {c.name: c for c in report.checks if c.name.startswith("jerk")}
    assert set(checks) == {"jerk (velocity differences)", "jerk (position differences)"}
    assert all(c.passed and "jerk_limited goal(s): peak" in c.detail for c in checks.values())
    assert report.limits["max_jerk"] == MAX_JERK.tolist()
    for key in ("velocity_jerk_checked", "position_jerk_checked"):
        peak = np.array(report.peaks[key])
        assert np.all(peak <= MAX_JERK * (1 + JERK_RELATIVE_TOLERANCE)), (key, peak)
        index = [PANDA.joint_names.index(name) for name in moving]
        assert np.all(peak[index] > 0.3 * MAX_JERK[index]), (key, peak)


def test_a_jerk_limited_goal_preempted_mid_motion_keeps_max_jerk(ros, tmp_path):
    path = tmp_path / "preempted.mcap"
    home = PANDA.home

    def body(h):
        first = accepted_then_moving(h, h.goal([J1, J2], [[home[0] + 1.5, home[1] + 0.5]]))
        tag, final = h.send(h.goal([J1, J2], [[home[0] - 0.5, home[1] - 0.3]]))
        assert final["event"] == "succeeded", h.client.events(tag)
        assert h.client.final_status(first, 5)["event"] == "preempted"

    recorded_run(ros, path, body, interpolator="jerk_limited")
    report = checked_both_ways(path)
    assert [(g.interpolator, g.verdict) for g in report.goals] == [
        ("jerk_limited", "preempted"), ("jerk_limited", "reached")]
    plans = [m.message for m in read_recording(path).on("/planned_trajectory")]
    assert np.abs(plans[-1].points[0].velocities).max() > 0.3  # the second started moving
    assert_jerk_limited(report, [J1, J2])


def test_a_canceled_jerk_limited_goal_brakes_within_max_jerk(ros, tmp_path):
    """interpolator set at run time: the recording's parameters say quintic, the goal's
    accepted status jerk_limited, and that decides."""
    path = tmp_path / "canceled.mcap"
    home = PANDA.home

    def body(h):
        assert all(r.successful for r in h.set_parameters(interpolator="jerk_limited"))
        tag = accepted_then_moving(h, h.goal([J1, J3], [[home[0] + 2.0, home[2] - 1.5]]))
        assert h.cancel().success
        assert h.client.final_status(tag, 5)["event"] == "canceled"
        assert h.spin_until(lambda: not h.last_state()[1].any(), 10)

    recorded_run(ros, path, body)
    report = checked_both_ways(path)
    assert read_recording(path).parameters["interpolator"] == "quintic"
    assert [(g.interpolator, g.verdict) for g in report.goals] == [("jerk_limited", "canceled")]
    setpoints = [m.message for m in read_recording(path).on("/joint_setpoints")]
    assert max(abs(m.velocity[0]) for m in setpoints) > 0.5  # it was moving when canceled
    assert abs(setpoints[-1].position[0] - (home[0] + 2.0)) > 0.1  # and stopped short
    assert_jerk_limited(report, [J1, J3])


def test_a_quintic_goals_jerk_above_max_jerk_is_reported_not_a_failure(ros, tmp_path):
    """The control: a quintic goal canceled while it accelerates brakes at max_acceleration
    (the acceleration steps): its jerk is far above 7,500 rad/s^3, and still no violation."""
    path = tmp_path / "quintic.mcap"
    home = PANDA.home

    def body(h):
        tag = accepted_then_moving(h, h.goal([J1], [[home[0] + 2.5]]), seconds=0.3)
        assert h.cancel().success
        assert h.client.final_status(tag, 5)["event"] == "canceled"
        assert h.spin_until(lambda: not h.last_state()[1].any(), 10)

    recorded_run(ros, path, body)
    report = checked_both_ways(path)
    assert [(g.interpolator, g.verdict) for g in report.goals] == [("quintic", "canceled")]
    for key in ("velocity_jerk", "position_jerk"):
        assert report.peaks[key][0] > MAX_JERK[0] * (1 + JERK_RELATIVE_TOLERANCE), report.peaks
    assert all(c.passed for c in report.checks if c.name.startswith("jerk"))
    assert any("no jerk_limited goal" in note for note in report.notes)
