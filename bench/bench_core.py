"""Benchmark of the numerical core: plan and sample 7 joints x 100 waypoints with each method,
against scipy's CubicSpline on the same input in the same run; and jerk_limited (2 and 100
waypoints) against ruckig's own calculate and at_time.

    .venv/bin/python bench/bench_core.py [--repeat 60]

Reports median microseconds, each timed in alternating rounds with its reference so that the
ratio holds on a loaded machine. Targets (issue 2): planning in no more time than CubicSpline
takes to build (ratio <= 1.0; with times, with times and binding limits, and with the times from
the limits), and sampling p, v and a at 100,000 times in no more time than CubicSpline takes to
evaluate p, v and a (ratio <= 1.0). Issue 12: jerk_limited plans 2 waypoints in no more than 2x
ruckig's InputParameter and calculate of the same segment (one reused Ruckig, as plan keeps
one); 100 waypoints are reported against ruckig's calculations of the same segments (the knot
states plan chose), and sampling at 1 kHz against at_time at the same times. Issue 12 item 2:
goals from a moving state, timed from the limits, against the fastest monotone profile of
their family (`moving_starts`; --moving-states 0 skips it).
"""

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import ruckig
from scipy.interpolate import CubicSpline

from timing import paired_medians
from trajectory_server.interpolation import METHODS, TrajectoryError, plan, stop

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "test"))
# The references of the tests (closed-form trapezoid; the polynomials' shortest monotone
# duration by scan and bisection on dense samples) and their seeded states.
from test_moving_starts import (POLYNOMIALS, best_polynomial_duration, moving_state,
                                trapezoid_time)

JOINTS, KNOTS, SAMPLES = 7, 100, 100_000


def paired_us(function, reference, repeat):
    """Median us of function and of reference, timed in alternating rounds (`paired_medians`)."""
    return tuple(seconds * 1e6 for seconds in paired_medians(function, reference, repeat))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=60)
    parser.add_argument("--moving-states", type=int, default=40,
                        help="seeded start states per method and joints (0: skip)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(scale=0.3, size=(KNOTS, JOINTS)), axis=0)   # radians
    times = np.concatenate([[0], np.cumsum(rng.uniform(0.5, 1.5, KNOTS - 1))])  # seconds
    t = np.linspace(0, times[-1], SAMPLES)
    v_max, a_max = np.full(JOINTS, 2.0), np.full(JOINTS, 10.0)  # cubic and quintic stretch once

    spline = CubicSpline(times, q, bc_type="clamped")

    def build():
        return CubicSpline(times, q, bc_type="clamped")

    def evaluate():
        return spline(t), spline(t, 1), spline(t, 2)

    print(f"# bench_core: {JOINTS} joints x {KNOTS} waypoints, {SAMPLES} samples; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print("Each time is paired with scipy's CubicSpline on the same input (build, or evaluate p, v "
          "and a), timed in alternating rounds; the ratio is to that.\n")
    header = ("method", "plan us", "ratio", "plan+limits us", "ratio", "from limits us", "ratio",
              "sample p+v+a us", "ratio", "CubicSpline build / evaluate us")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for method in (m for m in METHODS if m != "jerk_limited"):  # below, against ruckig
        blend = {"blend_acceleration": 10.0} if method == "lspb" else {}
        traj = plan(q, times, method=method, **blend)
        cells, builds = [], []
        for function, reference in (
                (lambda: plan(q, times, method=method, **blend), build),
                (lambda: plan(q, times, method=method, max_velocity=v_max,
                              max_acceleration=a_max, **blend), build),
                (lambda: plan(q, None, method=method, max_velocity=v_max,
                              max_acceleration=a_max), build),
                (lambda: traj.sample(t), evaluate)):
            us, reference_us = paired_us(function, reference, args.repeat)
            cells += [f"{us:.0f}", f"{us / reference_us:.2f}"]
            builds.append(reference_us)
        cells.append(f"{min(builds[:3]):.0f}–{max(builds[:3]):.0f} / {builds[3]:.0f}")
        print(f"| {method} | " + " | ".join(cells) + " |")
    jerk_limited(q, rng, args.repeat)
    if args.moving_states:
        moving_starts(args.moving_states)


def jerk_limited(q, rng, repeat):
    """jerk_limited against ruckig alone, 2 and 100 waypoints, times from the limits."""
    limits = dict(max_velocity=np.full(JOINTS, 2.0), max_acceleration=np.full(JOINTS, 10.0),
                  max_jerk=np.full(JOINTS, 500.0))  # rad/s, rad/s^2, rad/s^3
    print("\njerk_limited (7 joints, times from the limits, max_jerk 500 rad/s^3) against "
          "ruckig: calculate (InputParameter, one Ruckig, a Trajectory per segment) and "
          "at_time, each timed in alternating rounds with it.\n")
    header = ("waypoints", "plan us", "ruckig us", "ratio", "sample 1 kHz us", "at_time us",
              "ratio", "samples", "plan + sample us", "ratio")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for knots in (q[:1] + rng.uniform(-1.0, 1.0, (1, JOINTS)) * [[0], [1]], q):
        traj = plan(knots, None, method="jerk_limited", **limits)
        segments = _ruckig_segments(traj, limits)
        calculate = _ruckig_calculate(segments)
        trajectories = calculate()
        t = np.arange(0.0, traj.duration, 1e-3)
        per_segment = [(t[(t >= start) & (t < end)] - start).tolist()
                       for start, end in zip(traj.knot_times[:-1, 0], traj.knot_times[1:, 0])]

        def at_times():
            return [[r.at_time(x) for x in ts] for r, ts in zip(trajectories, per_segment)]

        def fresh():
            return plan(knots, None, method="jerk_limited", **limits)

        plan_us, ruckig_us = paired_us(fresh, calculate, repeat)
        sample_us, at_time_us = paired_us(lambda: traj.sample(t), at_times, repeat)
        both_us, reference_us = paired_us(lambda: fresh().sample(t),
                                          lambda: (calculate(), at_times()), repeat)
        print(f"| {len(knots)} | {plan_us:.0f} | {ruckig_us:.0f} | {plan_us / ruckig_us:.2f} | "
              f"{sample_us:.0f} | {at_time_us:.0f} | {sample_us / at_time_us:.2f} | {len(t)} | "
              f"{both_us:.0f} | {both_us / reference_us:.2f} |")


def moving_starts(states):
    """Goals timed from the limits from a moving state toward the target (issue 12 item 2):
    durations against the fastest monotone profile of the family from that state, and against
    the trapezoid from it (the fastest of any motion within the limits; jerk_limited plans
    with max_jerk = 500 max_acceleration and is the reference family), and how many plans pass
    a target or reverse on 4001 samples. States whose family has no monotone profile are
    counted apart: the plan should brake first (start_state), and then takes the brake
    (`stop`) and the plan from rest where it stops, which the last but one column compares to
    the trapezoid; a plan there is counted in "overshoot or reversal" if it has one. Plan times
    are the fastest of 5 calls."""
    print(f"\nMoving starts: {states} seeded states toward the target per row (test_moving_starts"
          f".moving_state), times from the limits; ratios of the duration (synchronize=False: "
          f"each joint's arrival) to the family's fastest monotone one and to the trapezoid "
          f"from the state.\n")
    header = ("method", "joints", "sync", "no monotone profile", "braked first",
              "ratio median", "ratio worst", "to trapezoid median", "overshoot or reversal",
              "braked: brake + plan to trapezoid", "plan us median")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for method in ("lspb",) + tuple(POLYNOMIALS) + ("jerk_limited",):
        for joints, synchronize in ((1, True), (7, True), (7, False)):
            row = _moving_row(method, joints, synchronize, states)
            print(f"| {method} | {joints} | {'yes' if synchronize else 'no'} | "
                  + " | ".join(row) + " |")


def _moving_row(method, joints, synchronize, states):
    """One row of `moving_starts`: its cells as text."""
    none = bad = 0
    ratios, to_trapezoid, micros, braked = [], [], [], []
    for seed in range(states):
        knots, v_max, a_max, v0, a0 = moving_state(np.random.default_rng(seed), joints, method)
        sign = np.sign(knots[1] - knots[0])
        d, u, w = np.abs(knots[1] - knots[0]), sign * v0, sign * a0
        trapezoid = np.array([trapezoid_time(*x) for x in zip(d, u, v_max, a_max)])
        groups = [np.arange(joints)] if synchronize else [[k] for k in range(joints)]
        best = trapezoid.copy() if method == "lspb" else np.full(joints, np.nan)
        for g in groups:
            if synchronize:
                trapezoid[g] = trapezoid[g].max()
            if method in POLYNOMIALS:
                best[g] = best_polynomial_duration(POLYNOMIALS[method], d[g], u[g], w[g],
                                                   v_max[g], a_max[g])
            elif method == "lspb":
                best[g] = best[g].max()
        none += np.isnan(best).any() and method != "jerk_limited"
        extra = {"max_jerk": 500 * a_max} if method == "jerk_limited" else {}
        limits = dict(method=method, max_velocity=v_max, max_acceleration=a_max,
                      synchronize=synchronize, **extra)

        def planned():
            return plan(knots, None, start_velocity=v0, **limits,
                        start_acceleration=a0 if method in ("quintic", "jerk_limited") else None)

        try:
            traj = planned()
        except TrajectoryError as error:
            if error.reason == "start_state":  # as motion.plan_joint_goal: brake, then plan
                brake = stop(knots[0], v0, a_max)
                rest = plan(np.stack([brake.knot_positions[-1], knots[1]]), None, **limits)
                braked.append((brake.duration + rest.duration) / trapezoid.max())
            continue
        micros.append(_fastest_us(planned))
        t = np.linspace(0.0, traj.duration, 4001)
        q, qd, _ = traj.sample(t)
        bad += bool(np.any(sign * qd < -1e-9 * v_max) or np.any(sign * (q - knots[1]) > 1e-9))
        arrival = traj.knot_times[-1] if not synchronize else np.full(joints, traj.duration)
        to_trapezoid.append((arrival / trapezoid).max())
        if not np.isnan(best).any() and method != "jerk_limited":
            ratios.append((arrival / best).max())
    def median(values, form="{:.2f}"):
        return form.format(np.median(values)) if values else "-"

    return [str(none) if method != "jerk_limited" else "-", str(len(braked)), median(ratios),
            f"{max(ratios):.2f}" if ratios else "-", median(to_trapezoid), str(bad),
            median(braked), median(micros, "{:.0f}")]


def _fastest_us(function, calls=5):
    """The fastest of a few calls, in us (the plan after the reference's work, warm)."""
    fastest = np.inf
    for _ in range(calls):
        start = time.perf_counter()
        function()
        fastest = min(fastest, time.perf_counter() - start)
    return fastest * 1e6


def _ruckig_segments(traj, limits):
    """The (start, target) states of each segment of a jerk_limited plan, as ruckig input
    lists: the knots with the velocities (and 0 accelerations) the plan chose."""
    q = traj.knot_positions
    _, v, a = traj.sample(traj.knot_times[:, 0])
    v[-1] = a[-1] = 0.0
    states = [(q[i].tolist(), v[i].tolist(), a[i].tolist()) for i in range(len(q))]
    lists = {name: value.tolist() for name, value in limits.items()}
    return list(zip(states[:-1], states[1:])), lists


def _ruckig_calculate(segments):
    """A function that plans the segments with ruckig alone, as a user of it would."""
    pairs, limits = segments
    otg = ruckig.Ruckig(JOINTS)

    def calculate():
        inp = ruckig.InputParameter(JOINTS)
        inp.max_velocity, inp.max_acceleration = limits["max_velocity"], limits["max_acceleration"]
        inp.max_jerk = limits["max_jerk"]
        trajectories = []
        for start, target in pairs:
            inp.current_position, inp.current_velocity, inp.current_acceleration = start
            inp.target_position, inp.target_velocity, inp.target_acceleration = target
            trajectory = ruckig.Trajectory(JOINTS)
            otg.calculate(inp, trajectory)
            trajectories.append(trajectory)
        return trajectories
    return calculate


if __name__ == "__main__":
    main()
