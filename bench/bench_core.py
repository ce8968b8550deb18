"""Benchmark of the numerical core: plan and sample 7 joints x 100 waypoints with each method,
against scipy's CubicSpline on the same input in the same run.

    .venv/bin/python bench/bench_core.py [--repeat 60]

Reports median microseconds, each timed in alternating rounds with its CubicSpline reference so
that the ratio holds on a loaded machine. Targets (issue 2): planning in no more time than
CubicSpline takes to build (ratio <= 1.0; with times, with times and binding limits, and with the
times from the limits), and sampling p, v and a at 100,000 times in no more time than CubicSpline
takes to evaluate p, v and a (ratio <= 1.0).
"""

import argparse
import os
import platform

import numpy as np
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
    for method in METHODS:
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


if __name__ == "__main__":
    main()
