"""`trajectory_server check RUN.mcap`: verify a recorded run offline, from the file alone.

The limits come from the recording's `trajectory_server` metadata (max_velocity and
max_acceleration per joint times velocity_scaling and acceleration_scaling, max_jerk per joint,
rate_hz, goal_position_tolerance); options override them. The checks, on the setpoints
(`.../joint_setpoints`, sensor_msgs/JointState; time = header.stamp) and the goals (`.../status`,
`.../planned_trajectory`):

* the file itself: read_recording refuses a damaged one (exit 2, with the byte offset), and
  messages the recorder dropped (its closing record says how many) are a violation;
* stamps strictly increasing;
* the rate: ticks on the grid first stamp + k/rate_hz, no missed ticks (gaps in k);
* position continuity: no step above max_velocity * dt + POSITION_TOLERANCE (dt from the stamps,
  so a gap allows a longer step);
* velocity within max_velocity, as recorded and as position differences over dt;
* acceleration within max_acceleration, as recorded-velocity differences and as second divided
  differences of the positions (not inside linear goals, whose velocity jumps by design);
* jerk (JointState carries no accelerations): second divided differences of the recorded
  velocities and third divided differences of the positions, reported per joint everywhere
  (but inside linear goals) and checked against max_jerk inside jerk_limited goals only (from
  a goal's start to the next goal's: its hold, and the jerk-limited brake after a cancel or an
  abort, included); the other interpolators do not bound jerk;
* every accepted goal reached its last planned point within goal_position_tolerance at its end
  time, or was preempted, canceled or aborted, as its final status says.

A difference quotient is the mean of the derivative over its interval (a second divided
difference: a positively weighted mean of the acceleration; a third one, of the jerk), so it
cannot exceed a limit that the trajectory itself respects: at a switch between two phases of
constant jerk it shows a value between the two, not more. Only floating-point rounding of the
recorded values (ROUNDING, far above what sampling a polynomial loses) and the planner's
relative tolerance are allowed on top (RELATIVE_TOLERANCE, JERK_RELATIVE_TOLERANCE).
Radians, seconds; stamps are integer nanoseconds.
Exit codes of `main`: 0 PASS, 1 a violation, 2 a file that cannot be checked.
"""

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field
from decimal import Decimal, InvalidOperation
from typing import NamedTuple

import numpy as np

from . import _cdr
from .messages import key_values, stamp_ns
from .recording_reader import read_recording
from .recording_schema import RecordingError

SETPOINTS, STATUS, PLANS = "/joint_setpoints", "/status", "/planned_trajectory"
JOINT_STATE = "sensor_msgs/msg/JointState"
"""The type of the setpoints."""
POSITION_TOLERANCE = 1e-9
"""rad: how far a setpoint step may go beyond max_velocity * dt (position continuity)."""
ROUNDING = 1e-10
"""rad for positions, rad/s for velocities: the rounding error allowed on each recorded value
in the difference quotients (a sampled polynomial is off by ~1e-15 rad)."""
RELATIVE_TOLERANCE = 1e-9
"""Relative margin on the velocity and acceleration limits (the planner holds them to 1e-12)."""
JERK_RELATIVE_TOLERANCE = 0.01
"""Relative margin on max_jerk: the 1 % the jerk_limited planner's tests allow its finite
differences (measured on the node's recordings: within 1e-9)."""
GRID_TOLERANCE_NS = 1000
"""ns: how far a stamp may be off the grid first stamp + k/rate_hz (the node rounds to 1 ns)."""
END_TOLERANCE_NS = 1000
"""ns, plus 1e-8 of the duration: the `duration` in a status has 9 significant digits, so the
setpoint at a goal's end is the first one stamped at or after end - this."""
STATUS_GRACE = 0.5
"""Seconds: a goal that ends this long before the last setpoint must have its final status."""
DEFAULT_GOAL_TOLERANCE = 1e-3
"""rad: the node's default goal_position_tolerance, used if the recording has none."""
FINAL_EVENTS = ("succeeded", "preempted", "canceled", "aborted")
ENDED_EARLY = ("preempted", "canceled", "aborted")
"""Final events of a goal that ended before its plan did: valid outcomes, not violations (the
node aborts a goal on a tracking error or an action tolerance violation, and brakes)."""
JERK_LIMITED = "jerk_limited"
"""The interpolator whose goals bound jerk (their `accepted` status's `interpolator`)."""
MOTION_SEGMENT = 32768
"""Setpoint pairs per pass of the motion checks: few enough for the temporaries to stay in the
CPU cache (over all pairs at once, page faults and memory traffic took most of the time)."""


class CheckError(ValueError):
    """A recording that cannot be checked (no setpoints, no limits)."""


@dataclass
class Check:
    name: str
    passed: bool
    detail: str


@dataclass
class Goal:
    goal_id: str
    client_tag: str
    interpolator: str
    start: float          # seconds after the first setpoint stamp
    duration: float       # seconds
    outcome: str          # the final event, or "" if the recording has none
    final_error: float    # rad, max over joints at the end (succeeded goals), else nan
    verdict: str
    passed: bool


@dataclass
class Report:
    path: str
    truncated: bool
    topic: str
    joints: list
    setpoint_count: int
    span: float                   # seconds from the first to the last setpoint stamp
    limits: dict                  # max_velocity, max_acceleration (per joint), rate_hz, ...
    rate: dict
    peaks: dict                   # per-joint peaks of each estimate
    goals: list = field(default_factory=list)
    rejected: list = field(default_factory=list)
    checks: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def passed(self):
        return all(c.passed for c in self.checks)

    def to_dict(self):
        data = asdict(self)
        data["passed"] = self.passed
        data["verdict"] = "PASS" if self.passed else "FAIL"
        data["tolerances"] = {"position_step_rad": POSITION_TOLERANCE, "rounding": ROUNDING,
                              "relative": RELATIVE_TOLERANCE,
                              "jerk_relative": JERK_RELATIVE_TOLERANCE,
                              "grid_ns": GRID_TOLERANCE_NS}
        return _finite(data)

    def format(self):
        """The report as text: setpoints, rate, a table per joint, per goal, per check."""
        lines = [f"recording: {self.path}"]
        if self.truncated:
            lines.append("TRUNCATED: the file ends before its footer (cut off, e.g. by "
                         "kill -9); checking what it holds up to its last complete chunk")
        lines.append(f"setpoints: {self.setpoint_count} on {self.topic}, {len(self.joints)} "
                     f"joints, {self.span:.3f} s")
        lines += [f"note: {n}" for n in self.notes]
        r = self.rate
        lines.append(f"rate: {r['rate_hz']:g} Hz nominal, {r['mean_hz']:.3f} Hz mean; period "
                     f"error p50 {r['period_error_p50'] * 1e6:.3f} us, p99 "
                     f"{r['period_error_p99'] * 1e6:.3f} us, max "
                     f"{r['period_error_max'] * 1e6:.3f} us; gaps > 2 periods: "
                     f"{len(r['gaps'])}; missed ticks: {r['missed_ticks']}")
        if r["latency_p50"] is not None:
            lines.append(f"log time - stamp: p50 {r['latency_p50'] * 1e3:.3f} ms, p99 "
                         f"{r['latency_p99'] * 1e3:.3f} ms, max {r['latency_max'] * 1e3:.3f} ms")
        p, lim = self.peaks, self.limits
        lines += ["", _table(
            ["joint", "max_velocity", "peak |v|", "peak |dq/dt|", "max_acceleration",
             "peak |dv/dt|", "peak |d2q/dt2|"],
            [[name, _num(lim["max_velocity"][j]), _num(p["velocity"][j]),
              _num(p["position_velocity"][j]), _num(lim["max_acceleration"][j]),
              _num(p["velocity_acceleration"][j]), _num(p["position_acceleration"][j])]
             for j, name in enumerate(self.joints)]) + "  (rad/s, rad/s^2)"]
        jmax = lim.get("max_jerk") or [None] * len(self.joints)
        lines += ["", _table(
            ["joint", "max_jerk", "peak |d2v/dt2|", "peak |d3q/dt3|",
             f"in {JERK_LIMITED} goals: |d2v/dt2|", "|d3q/dt3|"],
            [[name, "-" if jmax[j] is None else _num(jmax[j]),
              *(_num(p[key][j]) for key in ("velocity_jerk", "position_jerk",
                                            "velocity_jerk_checked", "position_jerk_checked"))]
             for j, name in enumerate(self.joints)]) + "  (rad/s^3)"]
        if self.goals:
            lines += ["", _table(
                ["goal", "client_tag", "interpolator", "start [s]", "duration [s]", "outcome",
                 "final error [rad]", "verdict"],
                [[g.goal_id, g.client_tag, g.interpolator, f"{g.start:.3f}",
                  f"{g.duration:.3f}", g.outcome or "-",
                  "-" if math.isnan(g.final_error) else f"{g.final_error:.3g}", g.verdict]
                 for g in self.goals])]
        if self.rejected:
            lines.append(f"rejected goals: {', '.join(self.rejected)}")
        lines += ["", _table(["check", "result", "detail"],
                             [[c.name, "ok" if c.passed else "FAIL", c.detail]
                              for c in self.checks])]
        lines += ["", "PASS" if self.passed else "FAIL"]
        return "\n".join(lines)


def _num(value):
    """A limit or peak for a table: inf, - (none: no such samples), or 4 decimals."""
    if value is not None and math.isnan(value):
        return "-"
    return "inf" if value is None or math.isinf(value) else f"{value:.4f}"


def _table(header, rows):
    widths = [max(len(str(x)) for x in column) for column in zip(header, *rows)]
    return "\n".join("  ".join(str(x).ljust(w) for x, w in zip(row, widths)).rstrip()
                     for row in [header, *rows])


def _finite(value):
    """JSON-safe: inf and nan become None."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _seconds_ns(text):
    """A decimal seconds string ('1700000000.123456789') as exact integer nanoseconds."""
    try:
        return int(Decimal(text) * 1_000_000_000)
    except (InvalidOperation, TypeError, ValueError):
        return None


def _per_joint(value, joints, name):
    """A scalar or per-joint list as a float array over `joints` (CheckError if it is not)."""
    try:
        values = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise CheckError(f"{name} is {value!r}: not a number or a list of numbers") from None
    if np.isnan(values).any():  # a NaN limit would let every value pass
        raise CheckError(f"{name} is {value!r}: NaN is no limit")
    if values.size == 1:
        return np.full(len(joints), float(values[0]))
    if values.size != len(joints):
        raise CheckError(f"{name} has {values.size} values for {len(joints)} joints "
                         f"({', '.join(joints)})")
    return values


def _limits(parameters, overrides, joints, stamps_ns, notes):
    """Effective limits: the recorded parameters (times the scalings), or the overrides as
    given; max_jerk None if neither has it (recordings made before the node had it)."""
    def recorded(name, scale=None, required=True):
        if name in overrides:
            return _per_joint(overrides[name], joints, name)
        value = parameters.get(name)
        if value is None or (isinstance(value, list) and not value):
            if not required:
                return None
            raise CheckError(f"the recording has no {name} (no trajectory_server metadata?); "
                             f"give --{name.replace('_', '-')}")
        values = _per_joint(value, joints, name)
        recorded_joints = parameters.get("joint_names") or []
        if sorted(recorded_joints) == sorted(joints) and len(recorded_joints) == len(values):
            values = values[[recorded_joints.index(n) for n in joints]]
        return values * float(parameters.get(scale, 1.0) if scale else 1.0)

    vmax = recorded("max_velocity", "velocity_scaling")
    amax = recorded("max_acceleration", "acceleration_scaling")
    jmax = recorded("max_jerk", required=False)
    tolerance = overrides.get("goal_position_tolerance",
                              parameters.get("goal_position_tolerance"))
    if tolerance is None:
        tolerance = DEFAULT_GOAL_TOLERANCE
        notes.append(f"no goal_position_tolerance recorded: using {tolerance} rad")
    rate_hz = parameters.get("rate_hz")
    if rate_hz is None:
        steps = np.diff(stamps_ns)
        rate_hz = 1e9 / float(np.median(steps[steps > 0])) if np.any(steps > 0) else 1.0
        notes.append(f"no rate_hz recorded: using {rate_hz:.6g} Hz from the median stamp step")
    overridden = [n for n in ("max_velocity", "max_acceleration", "max_jerk",
                              "goal_position_tolerance") if n in overrides]
    if overridden:
        notes.append(f"overridden: {', '.join(overridden)} (used as given)")
    return vmax, amax, jmax, float(tolerance), float(rate_hz)


class _Layout(NamedTuple):
    """Where a JointState's fields lie in its CDR bytes, from one message (_cdr.field_spans):
    its size; the offsets of header.stamp's sec and nanosec; the bytes from `start` on that
    every row of this layout repeats (frame_id, the names: `reference`, where `mask` is 0xFF;
    the padding between them is not compared, rclpy leaves it uninitialised); the positions
    and velocities: (offset of the count, count, offset of the doubles) each."""
    size: int
    sec: int
    nanosec: int
    start: int
    reference: np.ndarray
    mask: np.ndarray
    sequences: tuple


def _layout(row, message_class):
    """The _Layout of the JointState whose CDR bytes are `row` (uint8); None unless they are
    little-endian CDR with a position for every name."""
    data = row.tobytes()
    if data[:2] != _cdr.LITTLE_ENDIAN:
        return None
    try:
        spans = _cdr.field_spans(data, message_class)
    except _cdr.CdrError:
        return None
    (sec, _), (nanosec, _), frame_id = spans["header"]  # std_msgs/Header: stamp, frame_id
    fixed = [frame_id, *spans["name"]]  # and the names' count, then each name
    start, stop = fixed[0][0], fixed[-1][1]
    mask = np.zeros(stop - start, np.uint8)
    for begin, end in fixed:
        mask[begin - start:end - start] = 0xFF
    sequences = tuple((count[0], int.from_bytes(data[slice(*count)], "little"), values[0])
                      for count, values in (spans["position"], spans["velocity"]))
    if sequences[0][1] != len(spans["name"]) - 1:
        return None
    return _Layout(len(data), sec, nanosec, start, row[start:stop] & mask, mask, sequences)


class _Setpoints:
    """The setpoints as columns, filled block by block as read_recording reads (it stands in
    for a Table), so that each chunk's CDR bytes are let go once its rows are decoded: an hour
    at 1 kHz then takes the columns (~0.5 GB) rather than every chunk as well (~2 GB, and this
    kind of VM spends seconds per GB a process touches the first time). Rows of the first
    setpoint's layout (the node's always are) are decoded straight from the bytes, others
    message by message."""

    def __init__(self):
        self.count, self.capacity, self.reserved = 0, 0, 0
        self.topic = self.joints = self.layout = None
        self.stamps = self.log_time = self.positions = self.velocities = None
        self.has_velocity = True
        self.problem = None  # a CheckError met while reading, for check to raise afterwards

    def __len__(self):
        return self.count

    def reserve(self, count):
        self.reserved = count

    def add(self, block):
        if self.problem is not None:
            return
        if self.joints is None:
            if block.type != JOINT_STATE:
                self.problem = CheckError(f"{block.topic} carries {block.type}, not "
                                          f"{JOINT_STATE}")
                return
            first = block.message(0).message
            self.topic, self.joints = block.topic, list(first.name)
            self.layout = _layout(block.data[0], block.message_class)
            self.has_velocity = len(first.velocity) == len(first.name)
        rows = slice(self.count, self.count + len(block.data))
        self._room(rows.stop)
        self.log_time[rows] = block.log_time
        if not self._from_bytes(block.data, rows):
            self._decode(block, rows)
        self.count = rows.stop

    def columns(self):
        """Stamps (K,) ns, log times (K,) ns, positions (K, J), velocities (K, J) or None."""
        k = self.count
        return (self.stamps[:k], self.log_time[:k], self.positions[:k],
                self.velocities[:k] if self.has_velocity else None)

    def _room(self, rows):
        """Columns for `rows` setpoints: as many as reserved at first (np.empty only reserves
        the memory: rows never filled are never touched), twice as many when they run out."""
        if rows <= self.capacity:
            return
        capacity = max(rows, self.reserved, 2 * self.capacity)
        joints = len(self.joints)
        for name, shape in (("stamps", ()), ("log_time", ()), ("positions", (joints,)),
                            ("velocities", (joints,))):
            column = np.empty((capacity, *shape), np.int64 if not shape else float)
            if self.capacity:
                column[:self.count] = getattr(self, name)[:self.count]
            setattr(self, name, column)
        self.capacity = capacity

    def _from_bytes(self, raw, rows):
        """Fill `rows` from a block of CDR rows of the first setpoint's layout; False (nothing
        filled) unless every row has its size, fixed bytes and sequence counts."""
        layout = self.layout
        if layout is None or raw.shape[1] != layout.size:
            return False
        repeated = raw[:, layout.start:layout.start + len(layout.mask)]
        if ((repeated ^ layout.reference) & layout.mask).any():
            return False

        def columns(start, count, dtype):
            return raw[:, start:start + count * np.dtype(dtype).itemsize].view(dtype)

        if any((columns(at, 1, "<u4") != count).any() for at, count, _ in layout.sequences):
            return False
        self.stamps[rows] = columns(layout.sec, 1, "<i4")[:, 0]
        self.stamps[rows] *= 1_000_000_000
        self.stamps[rows] += columns(layout.nanosec, 1, "<u4")[:, 0]
        (_, joints, positions), (_, _, velocities) = layout.sequences
        self.positions[rows] = columns(positions, joints, "<f8")
        if self.has_velocity:
            self.velocities[rows] = columns(velocities, joints, "<f8")
        return True

    def _decode(self, block, rows):
        """Fill `rows` message by message (a CheckError for joints other than the first's)."""
        for i, k in enumerate(range(rows.start, rows.stop)):
            recorded = block.message(i)
            msg = recorded.message
            if list(msg.name) != self.joints or len(msg.position) != len(self.joints):
                self.problem = CheckError(
                    f"setpoint {k} (log time {recorded.log_time} ns) has joints "
                    f"{list(msg.name)} and {len(msg.position)} positions; the first had "
                    f"{self.joints}")
                return
            self.stamps[k] = stamp_ns(msg.header.stamp)
            self.positions[k] = msg.position
            if len(msg.velocity) == len(self.joints):
                self.velocities[k] = msg.velocity
            else:
                self.has_velocity = False


def check(path, overrides=None):
    """Check one recording; a Report. Raises RecordingError or CheckError for a file that
    cannot be checked. `overrides`: max_velocity (rad/s), max_acceleration (rad/s^2),
    max_jerk (rad/s^3, checked inside jerk_limited goals): a value or one per joint, used as
    given; goal_position_tolerance (rad); max_missed_ticks (0);
    machine_stalls: (begin_ns, end_ns) windows, on the clock of the stamps, in which a
    MachineWatch beside the node missed ticks too: the ticks the stream missed inside one (give
    or take a period) are the machine's, reported but not counted against max_missed_ticks."""
    overrides = dict(overrides or {})
    setpoints = _Setpoints()
    recording = read_recording(path, topics=(STATUS, PLANS), tables={SETPOINTS: setpoints})
    if setpoints.problem is not None:
        raise setpoints.problem
    if not len(setpoints):
        where = " before its first complete chunk" if recording.truncated else ""
        raise CheckError(f"{path}: no setpoints (a topic ending in {SETPOINTS}, "
                         f"sensor_msgs/msg/JointState) in the recording{where}")
    stamps, log_times, q, qd = setpoints.columns()
    joints = setpoints.joints
    notes = []
    vmax, amax, jmax, goal_tolerance, rate_hz = _limits(recording.parameters, overrides,
                                                        joints, stamps, notes)
    origin = int(stamps[0])
    report = Report(str(path), recording.truncated, setpoints.topic, joints, len(stamps),
                    (int(stamps[-1]) - origin) * 1e-9,
                    {"max_velocity": vmax.tolist(), "max_acceleration": amax.tolist(),
                     "max_jerk": None if jmax is None else jmax.tolist(),
                     "goal_position_tolerance": goal_tolerance, "rate_hz": rate_hz},
                    {}, {}, notes=notes)
    _recorder_check(recording.closing, report)
    increasing = np.diff(stamps) > 0
    detail = ""
    if not increasing.all():
        first_bad = int(np.argmin(increasing)) + 1
        detail = (f"{int((~increasing).sum())} out of order or repeated; the first is setpoint "
                  f"{first_bad}, t = {(stamps[first_bad] - origin) * 1e-9:.4f} s")
    report.checks.append(Check("setpoint stamps strictly increasing", not detail, detail))
    report.checks.append(_finite_check(stamps, q, qd, joints, origin))

    report.rate = _rate(stamps, log_times, rate_hz, increasing, report,
                        int(overrides.get("max_missed_ticks", 0)),
                        overrides.get("machine_stalls", ()))
    linear, jerk_limited, goals = _check_goals(recording, stamps, q, joints, goal_tolerance,
                                               report)
    _check_motion(stamps, q, qd, (vmax, amax, jmax), increasing, (linear, jerk_limited),
                  report)
    report.checks.append(goals)
    return report


def _recorder_check(closing, report):
    """From the recorder's closing record: messages it dropped (its writer fell behind) are a
    violation, since the run is not all in the file; a recorder that was not closed (its node
    killed) is a note. Files without the record (other writers, cut off) get neither."""
    if closing is None:
        return
    if not closing["closed"]:
        report.notes.append("the recorder was not closed (its node ended without closing it, "
                            "e.g. kill -9): messages of its last moments may be missing")
    dropped = closing["dropped"] or 0
    report.checks.append(Check(
        "no messages dropped by the recorder", dropped == 0,
        f"{dropped} of {closing['messages'] + dropped} messages dropped: the recording process "
        f"fell behind" if dropped else f"{closing['messages']} messages written"))


def _finite_check(stamps, q, qd, joints, origin):
    """NaN or Inf in a recorded position or velocity is a violation (the limit checks alone
    would let it pass: a comparison with NaN is false)."""
    bad = ~np.isfinite(q) if qd is None else ~(np.isfinite(q) & np.isfinite(qd))
    detail = ""
    if bad.any():
        i, j = np.argwhere(bad)[0]
        detail = (f"{int(bad.any(axis=1).sum())} setpoints with NaN or Inf; the first is "
                  f"{joints[j]} at t = {(stamps[i] - origin) * 1e-9:.4f} s (position "
                  f"{q[i, j]}, velocity {'-' if qd is None else qd[i, j]})")
    return Check("setpoint values finite", not detail, detail)


def _rate(stamps, log_times, rate_hz, increasing, report, allowed_missed=0, machine_stalls=()):
    """Rate statistics; adds the grid and missed-tick checks (at most `allowed_missed` beside
    those inside `machine_stalls`)."""
    origin = int(stamps[0])
    period_ns = 1e9 / rate_hz
    index = np.rint((stamps - origin) / period_ns)
    off_grid = np.abs((stamps - origin) - index * period_ns)
    steps = np.diff(index)
    dt_ns = np.diff(stamps)
    consecutive = (steps == 1) & increasing
    errors = np.abs(dt_ns[consecutive] - period_ns) * 1e-9
    gap_rows = np.flatnonzero(increasing & (dt_ns > 2 * period_ns + GRID_TOLERANCE_NS))
    missed = int(np.sum(np.maximum(steps[increasing] - 1, 0)))
    machine = _missed_inside(stamps[:-1][increasing], steps[increasing] - 1, period_ns,
                             machine_stalls) if machine_stalls else 0
    latency = (log_times - stamps) * 1e-9
    span = (int(stamps[-1]) - origin) * 1e-9
    error_p50, error_p99 = np.percentile(errors, [50, 99]) if errors.size else (0.0, 0.0)
    latency_p50, latency_p99 = np.percentile(latency, [50, 99])  # one partition each
    rate = {
        "rate_hz": rate_hz,
        "mean_hz": (len(stamps) - 1) / span if span > 0 else float("nan"),
        "period_error_p50": float(error_p50),
        "period_error_p99": float(error_p99),
        "period_error_max": float(errors.max()) if errors.size else 0.0,
        "off_grid_max": float(off_grid.max()) * 1e-9,
        "gaps": [{"t": (int(stamps[i]) - origin) * 1e-9, "length": float(dt_ns[i]) * 1e-9,
                  "missed_ticks": int(steps[i]) - 1} for i in gap_rows],
        "missed_ticks": missed,
        "machine_stall_ticks": machine,
        "latency_p50": float(latency_p50),
        "latency_p99": float(latency_p99),
        "latency_max": float(latency.max()),
    }
    bad_grid = off_grid > GRID_TOLERANCE_NS
    worst = int(np.argmax(off_grid))
    report.checks.append(Check(
        "stamps on the grid first + k/rate_hz", not bad_grid.any(),
        f"{int(bad_grid.sum())} off by more than {GRID_TOLERANCE_NS} ns; worst "
        f"{off_grid[worst] * 1e-3:.1f} us at t = {(stamps[worst] - origin) * 1e-9:.4f} s"
        if bad_grid.any() else f"max {off_grid[worst]:.0f} ns off"))
    if missed:
        longest = max(rate["gaps"], key=lambda g: g["length"], default=None)
        detail = (f"{missed} missed ticks; gaps longer than 2 periods: {len(rate['gaps'])}"
                  + (f", the longest {longest['length']:.4f} s at t = {longest['t']:.4f} s"
                     if longest else "")
                  + (f"; {machine} of them while the machine stalled (a bare tick loop beside "
                     f"the node missed ticks too), not counted" if machine_stalls else ""))
    else:
        detail = ""
    name = "no missed ticks" if allowed_missed == 0 else f"at most {allowed_missed} missed ticks"
    report.checks.append(Check(name, missed - machine <= allowed_missed, detail))
    return rate


def _missed_inside(before_ns, missed, period_ns, windows):
    """How many of the missed ticks lie inside one of the (begin_ns, end_ns) windows widened by
    a period each side: after the setpoint stamped before_ns[i], ticks before_ns[i] + m*period
    for m = 1 .. missed[i] were missed."""
    merged = _merged(windows, round(period_ns))  # overlapping windows once
    gaps = missed > 0
    before_ns, missed = before_ns[gaps], missed[gaps]
    inside = 0
    for begin, end in merged:  # integer ns differences, then periods
        first = np.maximum(1, np.ceil((begin - before_ns) / period_ns))
        last = np.minimum(missed, np.floor((end - before_ns) / period_ns))
        inside += int(np.maximum(0, last - first + 1).sum())
    return inside


class _Level(NamedTuple):
    """The divided differences of one order over a segment's pairs of setpoints: entry c
    differences entries lo[c] and hi[c] of the order below (of the setpoints, for the first
    order); `begin`, `end`: the stamps (ns) of its first and last setpoint, `at`: the one a
    violation is reported at; `span`: (n, 1) s from first to last; `rounding`: (n, 1) how far
    rounding of ROUNDING in each recorded value moves it (k! times the k-th difference: a
    factor k for each order); `owned`: how many, from the first, begin in the segment's own
    pairs (the rest are the next segment's); `keys`: the index of each one's first setpoint,
    or None where every pair is contiguous (then lo and hi are slices)."""
    order: int
    lo: object
    hi: object
    begin: np.ndarray
    end: np.ndarray
    at: np.ndarray
    span: np.ndarray
    rounding: np.ndarray
    owned: int
    keys: object

    def of(self, values):
        """The order's differences of `values` (the order below's, or the setpoints')."""
        return self.order * (values[self.hi] - values[self.lo]) / self.span

    def next(self, boundary):
        """The order above: differences of consecutive entries of this one (no gap between
        them); `boundary`: the index of the first setpoint past the segment's own pairs."""
        count = len(self.begin)
        if self.keys is None:
            lo, hi, keys = slice(0, max(count - 1, 0)), slice(1, count), None
            owned = min(MOTION_SEGMENT, max(count - 1, 0))
        else:
            lo = np.flatnonzero(np.diff(self.keys) == 1)
            hi, keys = lo + 1, self.keys[lo]
            owned = int(np.searchsorted(keys, boundary))
        begin, end = self.begin[lo], self.end[hi]
        span = (end - begin)[:, None] * 1e-9
        order = self.order + 1
        return _Level(order, lo, hi, begin, end, self.begin[hi], span,
                      order * (self.rounding[lo] + self.rounding[hi]) / span, owned, keys)


def _levels(stamps, every, a, contiguous):
    """The first three orders of divided differences over the segment of pairs (i, i+1)
    every[a:a + MOTION_SEGMENT], with the two pairs after it (the second and third differences
    that begin in the segment end there)."""
    stop = min(a + MOTION_SEGMENT + 2, len(every))
    rows = slice(a, stop) if contiguous else every[a:stop]
    after = slice(a + 1, stop + 1) if contiguous else rows + 1
    begin, end = stamps[rows], stamps[after]
    span = (end - begin)[:, None] * 1e-9
    first = _Level(1, rows, after, begin, end, begin, span, 2 * ROUNDING / span,
                   min(MOTION_SEGMENT, len(begin)), None if contiguous else rows)
    boundary = every[a + MOTION_SEGMENT] if a + MOTION_SEGMENT < len(every) else len(stamps)
    second = first.next(boundary)
    return first, second, second.next(boundary)


def _check_motion(stamps, q, qd, limits, increasing, windows, report):
    """Position continuity, velocity, acceleration and jerk checks; per-joint peaks.
    `limits`: max_velocity, max_acceleration (J,), max_jerk (J,) or None; `windows`: the
    (start, end) ns of the linear goals (no acceleration checked) and of the jerk_limited ones
    (jerk checked). Evaluated MOTION_SEGMENT pairs of setpoints at a time."""
    vmax, amax, jmax = limits
    linear, jerk_limited = windows
    joints, origin = report.joints, int(stamps[0])
    vlim = vmax * (1 + RELATIVE_TOLERANCE)
    alim = amax * (1 + RELATIVE_TOLERANCE)
    jlim = None if jmax is None else jmax * (1 + JERK_RELATIVE_TOLERANCE)
    checked = jerk_limited if jmax is not None else ()
    continuity, recorded, speeds, accelerations, curvatures = (_Limit(name) for name in (
        "position continuity", "velocity (recorded)", "velocity (position differences)",
        "acceleration (velocity differences)", "acceleration (position differences)"))
    jerks = {source: (_Limit(""), _Limit(f"jerk ({source} differences)"))  # (peak, check)
             for source in ("velocity", "position")}
    if qd is not None:
        for a in range(0, len(qd), MOTION_SEGMENT):
            v = np.abs(qd[a:a + MOTION_SEGMENT])
            recorded.add(v - vlim, stamps[a:a + MOTION_SEGMENT],
                         lambda i, j: f"{v[i, j]:.6g} rad/s > {vmax[j]:.6g}", v)

    every = np.flatnonzero(increasing)  # pairs (i, i+1) with time between
    contiguous = len(every) == len(increasing)  # every pair: slices rather than gathers
    for a in range(0, len(every), MOTION_SEGMENT):
        first, second, third = _levels(stamps, every, a, contiguous)
        own = slice(first.owned)
        difference = q[first.hi] - q[first.lo]
        step, pair_dt, pair_start = np.abs(difference[own]), first.span[own], first.begin[own]
        continuity.add(
            step - (vmax * pair_dt + POSITION_TOLERANCE), pair_start,
            lambda i, j: f"step {step[i, j]:.6g} rad > max_velocity * dt + "
                         f"{POSITION_TOLERANCE:g} = "
                         f"{vmax[j] * pair_dt[i, 0] + POSITION_TOLERANCE:.6g} rad")
        slope = difference / first.span
        _estimate(speeds, first, slope, vlim, "rad/s", vmax, ())
        curvature = second.of(slope)
        _estimate(curvatures, second, curvature, alim, "rad/s^2", amax, linear)
        _jerk(jerks["position"], third, third.of(curvature), jlim, jmax, linear, checked)
        if qd is not None:
            rate = first.of(qd)
            _estimate(accelerations, first, rate, alim, "rad/s^2", amax, linear)
            _jerk(jerks["velocity"], second, second.of(rate), jlim, jmax, linear, checked)

    nan = np.full(len(joints), np.nan)
    peaks = {}
    report.checks.append(continuity.check(joints, origin))
    if qd is not None:
        report.checks.append(recorded.check(joints, origin))
        peaks["velocity"] = recorded.peak
    report.checks.append(speeds.check(joints, origin))
    peaks["position_velocity"] = speeds.peak
    if qd is None:
        report.notes.append("the setpoints carry no velocities: the recorded-velocity checks "
                            "are skipped")
        for name in ("velocity", "velocity_acceleration", "velocity_jerk",
                     "velocity_jerk_checked"):
            peaks[name] = nan
    else:
        report.checks.append(accelerations.check(joints, origin))
        peaks["velocity_acceleration"] = accelerations.peak
    report.checks.append(curvatures.check(joints, origin))
    peaks["position_acceleration"] = curvatures.peak
    for source, (peak, check) in jerks.items():
        if source == "velocity" and qd is None:
            continue
        peaks[f"{source}_jerk"], peaks[f"{source}_jerk_checked"] = peak.peak, check.peak
        if jmax is not None:
            report.checks.append(check.check(joints, origin, _jerk_checked(check, joints,
                                                                            len(checked))))
    _motion_notes(report, linear, jerk_limited, jmax)
    report.peaks = {k: np.asarray(nan if v is None else v, dtype=float).tolist()
                    for k, v in peaks.items()}


def _estimate(limit, level, values, allowed, unit, shown, linear):
    """Add the owned |values| of one order (outside the `linear` windows) to `limit`, each
    against `allowed` plus its rounding; `shown`: the limits the text names."""
    own = slice(level.owned)
    keep = _outside(level.begin[own], level.end[own], linear)
    kept = _kept(np.abs(values[own]), keep)
    limit.add(kept - (allowed + _kept(level.rounding[own], keep)), _kept(level.at[own], keep),
              lambda i, j: f"{kept[i, j]:.6g} {unit} > {shown[j]:.6g}", kept)


def _jerk(limits, level, values, allowed, shown, linear, checked):
    """The owned |jerk| estimates of one order: outside the linear windows into the peak
    (limits[0]); inside the `checked` (jerk_limited) windows against `allowed` (limits[1])."""
    peak, check = limits
    own = slice(level.owned)
    magnitude = np.abs(values[own])
    peak.add(None, None, None, _kept(magnitude, _outside(level.begin[own], level.end[own],
                                                         linear)))
    if not checked:
        return
    inside = _inside(level.begin[own], level.end[own], checked)
    kept = magnitude[inside]
    check.add(kept - (allowed + level.rounding[own][inside]), level.at[own][inside],
              lambda i, j: f"{kept[i, j]:.6g} rad/s^3 > {shown[j]:.6g}", kept)


def _jerk_checked(check, joints, goals):
    """A passing jerk check's detail: where it was checked, and the peak there."""
    if check.peak is None:
        return f"no setpoints inside a {JERK_LIMITED} goal ({goals} such goals)"
    j = int(np.argmax(check.peak))
    return (f"inside {goals} {JERK_LIMITED} goal(s): peak {check.peak[j]:.6g} rad/s^3 "
            f"({joints[j]})")


def _motion_notes(report, linear, jerk_limited, jmax):
    """What the motion checks left out, and why."""
    if linear:
        report.notes.append(f"acceleration not checked inside {len(linear)} linear goal(s): "
                            f"their velocity jumps at the knots by design")
    if jmax is None:
        report.notes.append("no max_jerk recorded (give --max-jerk): peak jerk reported, "
                            "not checked")
    elif not jerk_limited:
        report.notes.append(f"no {JERK_LIMITED} goal: peak jerk reported, not checked (the "
                            f"other interpolators do not bound jerk)")


class _Limit:
    """One limit check and the per-joint peak of its values, gathered segment by segment with
    the result of one pass over all rows (the first worst row wins; a NaN passes here, and fails
    the separate "setpoint values finite" check)."""

    def __init__(self, name):
        self.name, self.top, self.over, self.worst, self.peak = name, None, 0, None, None

    def add(self, excess, stamps, what, values=None):
        """`excess` (n, J): value minus allowed, > 0 a violation, for rows stamped `stamps`
        (ns), or None (a peak only); what(i, j): the text of the violation at row i;
        `values` (n, J): the peak's."""
        if values is not None and len(values):
            peak = values.max(axis=0)
            self.peak = peak if self.peak is None else np.maximum(self.peak, peak)
        if excess is None or not excess.size:
            return
        top = excess.max()
        self.top = top if self.top is None else np.maximum(self.top, top)
        if top > 0:
            self.over += int((excess > 0).sum())
            if self.worst is None or top > self.worst[0]:
                i, j = np.unravel_index(np.argmax(excess), excess.shape)
                self.worst = (top, j, stamps[i], what(i, j))

    def check(self, joints, origin_ns, passed=""):
        """The Check: `passed` is its detail when it passes."""
        if self.top is None or not self.top > 0:
            return Check(self.name, True, passed)
        _, j, stamp, text = self.worst
        return Check(self.name, False, f"{self.over} samples over; worst {joints[j]} at t = "
                                       f"{(stamp - origin_ns) * 1e-9:.4f} s, {text}")


def _outside(begin_ns, end_ns, windows):
    """(K,) True where [begin, end] overlaps none of the (start, end) ns windows; None (all)
    without windows."""
    if not windows:
        return None
    hit = np.zeros(len(begin_ns), dtype=bool)
    for start, end in windows:
        hit |= (end_ns >= start) & (begin_ns <= end)
    return ~hit


def _inside(begin_ns, end_ns, windows):
    """(K,) True where [begin, end] lies inside one of the (start, end) ns windows, those that
    touch or overlap merged (a stencil across two consecutive goals' switch is inside)."""
    hit = np.zeros(len(begin_ns), dtype=bool)
    for start, end in _merged(windows):
        hit |= (begin_ns >= start) & (end_ns <= end)
    return hit


def _merged(windows, margin=0):
    """The (begin, end) windows widened by `margin` each side, sorted, those that touch or
    overlap joined; empty ones (end before begin) left out."""
    merged = []
    for begin, end in sorted((int(b) - margin, int(e) + margin) for b, e in windows if e >= b):
        if merged and begin <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], end)
        else:
            merged.append([begin, end])
    return merged


def _kept(values, keep):
    """The rows of `values` that `keep` (from _outside) keeps."""
    return values if keep is None else values[keep]


def _check_goals(recording, stamps, q, joints, tolerance, report):
    """Fill in the goal table; returns the (start, end) ns windows of the linear goals (start
    to end) and of the jerk_limited ones (start to the next goal's start, or the last
    setpoint: the hold after the goal, or the brake after its cancel or abort, belongs to it),
    and the goals check. A goal runs until the earliest start of the goals accepted after it
    (those that start before it drop it: then it has no window)."""
    origin, last = int(stamps[0]), int(stamps[-1])
    plans, statuses = [], []
    for i, recorded in enumerate(recording.messages):
        if recorded.topic.endswith(PLANS):
            plans.append((i, recorded))
        elif recorded.topic.endswith(STATUS):
            statuses.append((i, recorded))
    accepted, finals = [], {}
    for i, recorded in statuses:
        values = key_values(recorded.message)
        event, goal_id = values.get("event"), values.get("goal_id", "")
        if event == "accepted":
            accepted.append((i, values))
        elif event in FINAL_EVENTS and goal_id:
            finals.setdefault(goal_id, event)
        elif event == "rejected":
            report.rejected.append(f"{goal_id or '?'} ({values.get('reason', '')})")

    windows, violations, counts = {"linear": [], JERK_LIMITED: []}, [], {}
    for n, (index, values) in enumerate(accepted):
        goal_id = values.get("goal_id", "")
        start_ns = _seconds_ns(values.get("start"))
        duration_ns = _seconds_ns(values.get("duration"))
        plan = next((m.message for i, m in plans if i > index and start_ns is not None
                     and abs(stamp_ns(m.message.header.stamp) - start_ns) < 1_000_000), None)
        if plan is not None:
            start_ns = stamp_ns(plan.header.stamp)
        outcome = finals.get(goal_id, "")
        goal = Goal(goal_id, values.get("client_tag", ""), values.get("interpolator", ""),
                    float("nan"), float("nan"), outcome, float("nan"), "", True)
        if start_ns is None or duration_ns is None:
            goal.verdict, goal.passed = "accepted status without start or duration", False
        else:
            end_ns = start_ns + duration_ns
            goal.start, goal.duration = (start_ns - origin) * 1e-9, duration_ns * 1e-9
            if goal.interpolator in windows:
                following = [_seconds_ns(v.get("start")) for _, v in accepted[n + 1:]]
                runs_to = end_ns if goal.interpolator == "linear" else last
                windows[goal.interpolator].append(
                    (start_ns, min([runs_to] + [s for s in following if s])))
            _judge(goal, plan, end_ns, duration_ns, stamps, q, joints, tolerance, last)
        counts[goal.verdict.split(":")[0]] = counts.get(goal.verdict.split(":")[0], 0) + 1
        if not goal.passed:
            violations.append(f"goal {goal_id}: {goal.verdict}")
        report.goals.append(goal)
    summary = ", ".join(f"{v} {k}" for k, v in counts.items())
    return windows["linear"], windows[JERK_LIMITED], Check(
        "goals reached, preempted, canceled or aborted", not violations,
        "; ".join(violations) if violations else
        f"{len(accepted)} accepted" + (f": {summary}" if summary else ""))


def _judge(goal, plan, end_ns, duration_ns, stamps, q, joints, tolerance, last):
    """Set the verdict of one accepted goal."""
    if goal.outcome in ENDED_EARLY:
        goal.verdict = goal.outcome
        return
    if goal.outcome != "succeeded":
        if end_ns + STATUS_GRACE * 1e9 < last:
            goal.verdict, goal.passed = "no final status, though the recording goes on", False
        else:
            goal.verdict = "unfinished when the recording ends"
        return
    at = int(np.searchsorted(stamps, end_ns - END_TOLERANCE_NS - duration_ns * 1e-8))
    if at >= len(stamps):
        goal.verdict = "succeeded after the last setpoint in the recording"
        return
    if plan is None or not plan.points:
        goal.verdict, goal.passed = "succeeded, but no planned trajectory was recorded", False
        return
    final = dict(zip(plan.joint_names, plan.points[-1].positions))
    errors = [abs(q[at, j] - final[name]) for j, name in enumerate(joints) if name in final]
    goal.final_error = max(errors, default=0.0)
    if goal.final_error <= tolerance:
        goal.verdict = "reached"
    else:
        j = int(np.argmax([abs(q[at, k] - final[n]) if n in final else -1
                           for k, n in enumerate(joints)]))
        goal.verdict = (f"not reached: {joints[j]} is {goal.final_error:.6g} rad from its final "
                        f"position at t = {(stamps[at] - stamps[0]) * 1e-9:.4f} s (tolerance "
                        f"{tolerance:g} rad)")
        goal.passed = False


def _values(text):
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}")


def main(argv=None):
    """`trajectory_server check RUN.mcap [--json] [--max-velocity ...] ...`; the exit code."""
    parser = argparse.ArgumentParser(
        prog="trajectory_server check",
        description="Verify a recorded run from the file alone: setpoint stamps, rate, position "
                    "continuity, velocity, acceleration and (in jerk_limited goals) jerk limits, "
                    "goals. Exit 0 PASS, 1 FAIL, 2 if the file cannot be read.")
    parser.add_argument("recording", help="the .mcap file")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--max-velocity", type=_values, metavar="V[,V...]",
                        help="rad/s, one value or one per joint, instead of the recorded "
                             "max_velocity * velocity_scaling")
    parser.add_argument("--max-acceleration", type=_values, metavar="A[,A...]",
                        help="rad/s^2, one value or one per joint, instead of the recorded "
                             "max_acceleration * acceleration_scaling")
    parser.add_argument("--max-jerk", type=_values, metavar="J[,J...]",
                        help="rad/s^3, one value or one per joint, instead of the recorded "
                             "max_jerk (checked inside jerk_limited goals)")
    parser.add_argument("--position-tolerance", type=float, metavar="RAD",
                        help="rad, how close a succeeded goal must end to its final positions "
                             "(default: the recorded goal_position_tolerance)")
    parser.add_argument("--max-missed-ticks", type=int, default=0, metavar="N",
                        help="ticks the stream may have missed (machine stalls) and still pass "
                             "(default 0)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    overrides = {name: value for name, value in (
        ("max_velocity", args.max_velocity), ("max_acceleration", args.max_acceleration),
        ("max_jerk", args.max_jerk), ("goal_position_tolerance", args.position_tolerance),
        ("max_missed_ticks", args.max_missed_ticks)) if value is not None}
    try:
        report = check(args.recording, overrides)
    except (RecordingError, CheckError) as error:
        print(f"trajectory_server check: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"trajectory_server check: cannot read {args.recording}: "
              f"{error.strerror or error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report.to_dict(), indent=2))
    else:
        print(report.format())
    return 0 if report.passed else 1


if __name__ == "__main__":
    sys.exit(main())
