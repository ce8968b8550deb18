"""Benchmark of the numerical core: plan and sample 7 joints x 100 waypoints with each method,
against scipy's CubicSpline on the same input in the same run.

    .venv/bin/python bench/bench_core.py [--repeat 30]

Reports median microseconds. Targets (issue 2): planning in no more time than CubicSpline takes
to build (ratio <= 1.0; with times, with times and binding limits, and with the times from the
limits), and sampling p, v and a at 100,000 times in no more time than
CubicSpline takes to evaluate p, v and a (ratio <= 1.0).
"""

import argparse
import os
import platform

import numpy as np
from scipy.interpolate import CubicSpline

from timing import median_and_min
from trajectory_server.interpolation import METHODS, plan

JOINTS, KNOTS, SAMPLES = 7, 100, 100_000


def median_us(function, repeat):
    return median_and_min(function, repeat)[0] * 1e6


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(scale=0.3, size=(KNOTS, JOINTS)), axis=0)   # radians
    times = np.concatenate([[0], np.cumsum(rng.uniform(0.5, 1.5, KNOTS - 1))])  # seconds
    t = np.linspace(0, times[-1], SAMPLES)
    v_max, a_max = np.full(JOINTS, 2.0), np.full(JOINTS, 10.0)  # cubic and quintic stretch once

    spline_build = median_us(lambda: CubicSpline(times, q, bc_type="clamped"), args.repeat)
    spline = CubicSpline(times, q, bc_type="clamped")
    spline_eval = median_us(lambda: (spline(t), spline(t, 1), spline(t, 2)), args.repeat)

    print(f"# bench_core: {JOINTS} joints x {KNOTS} waypoints, {SAMPLES} samples; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"scipy CubicSpline: build {spline_build:.0f} us, evaluate p+v+a {spline_eval:.0f} us\n")
    header = ("method", "plan us", "ratio", "plan+limits us", "ratio", "from limits us", "ratio",
              "sample p+v+a us", "ratio")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for method in METHODS:
        blend = {"blend_acceleration": 10.0} if method == "lspb" else {}
        bare = median_us(lambda: plan(q, times, method=method, **blend), args.repeat)
        limited = median_us(lambda: plan(q, times, method=method, max_velocity=v_max,
                                         max_acceleration=a_max, **blend), args.repeat)
        timed = median_us(lambda: plan(q, None, method=method, max_velocity=v_max,
                                       max_acceleration=a_max), args.repeat)
        traj = plan(q, times, method=method, **blend)
        sample = median_us(lambda: traj.sample(t), args.repeat)
        print(f"| {method} | {bare:.0f} | {bare / spline_build:.2f} | {limited:.0f} | "
              f"{limited / spline_build:.2f} | {timed:.0f} | {timed / spline_build:.2f} | "
              f"{sample:.0f} | {sample / spline_eval:.2f} |")


if __name__ == "__main__":
    main()
