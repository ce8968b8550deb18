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
states plan chose), and sampling at 1 kHz against at_time at the same times.
"""

import argparse
import os
import platform

import numpy as np
import ruckig
from scipy.interpolate import CubicSpline

from timing import paired_medians
from trajectory_server.interpolation import METHODS, plan

JOINTS, KNOTS, SAMPLES = 7, 100, 100_000


def paired_us(function, reference, repeat):
    """Median us of function and of reference, timed in alternating rounds (`paired_medians`)."""
    return tuple(seconds * 1e6 for seconds in paired_medians(function, reference, repeat))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=60)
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
