"""Benchmark of Cartesian planning: a 2 s, 20 cm straight line at 1 kHz on the panda (2001
setpoints), planned with every check by `plan_cartesian_goal`, against a plain damped-least-squares
loop written here, on the same targets in the same run.

    .venv/bin/python bench/bench_cartesian.py [--repeat 20]

Reports median milliseconds per plan and microseconds per setpoint. "IK" is the planner's
per-sample solve (`cartesian._solve_samples`, timed by wrapping it), "plan" the whole call: input
checks, time law, path, IK with the unreachable/singularity/joint-jump checks, finite-difference
limit checks and the Hermite result. The plain loop warm-starts from the previous solution and
iterates q += J^T (J J^T + lambda^2 I)^-1 e to the same tolerances, with nothing else: no
singularity measure, no joint limits, no checks. Target (issue 4): <= 25 us per setpoint with
all the checks, so <= 50 ms for the line.
"""

import argparse
import os
import platform
import statistics
import time

import numpy as np
import pinocchio

from timing import median_and_min
from trajectory_server import cartesian
from trajectory_server.cartesian import CartesianSettings, plan_cartesian_goal, tip_pose
from trajectory_server.robot import load_robot

RATE_HZ, DURATION, LENGTH = 1000.0, 2.0, 0.2  # Hz, s, m
TARGET_US_PER_SETPOINT, TARGET_MS_PER_PLAN = 25.0, 50.0


def plain_dls(robot, start, target_positions, target_rotations, tolerances):
    """The textbook loop: at each target, iterate FK, Jacobian, dq = J^T (J J^T + l^2 I)^-1 e."""
    model, data = robot.model, robot.model.createData()
    frame = model.getFrameId(robot.tip_frame)
    q = robot.configuration(start)
    n = len(start)
    damping = cartesian.DAMPING ** 2 * np.eye(6)
    error = np.zeros(6)
    position_tolerance, orientation_tolerance = tolerances
    solutions = np.empty((len(target_positions), n))
    for k, (position, rotation) in enumerate(zip(target_positions, target_rotations)):
        for _ in range(cartesian.MAX_IK_ITERATIONS):
            jacobian = pinocchio.computeFrameJacobian(model, data, q, frame,
                                                      pinocchio.LOCAL_WORLD_ALIGNED)[:, :n]
            placement = data.oMf[frame]
            error[:3] = position - placement.translation
            error[3:] = pinocchio.log3(rotation @ placement.rotation.T)
            if np.linalg.norm(error[:3]) <= position_tolerance and \
                    np.linalg.norm(error[3:]) <= orientation_tolerance:
                break
            q[:n] += jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping, error)
        solutions[k] = q[:n]
    return solutions


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    panda = load_robot("panda")
    p0, q0 = tip_pose(panda, panda.home)
    x, y, z, w = q0
    r0 = pinocchio.Quaternion(w, x, y, z).toRotationMatrix()
    ik_seconds = []
    solve_samples = cartesian._solve_samples

    def timed_solve(*arguments):
        start = time.perf_counter()
        result = solve_samples(*arguments)
        ik_seconds.append(time.perf_counter() - start)
        return result

    cartesian._solve_samples = timed_solve
    print(f"# bench_cartesian: panda, {LENGTH * 100:g} cm line in {DURATION:g} s at "
          f"{RATE_HZ:g} Hz; {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}, pinocchio "
          f"{pinocchio.__version__}; median (min) of {args.repeat}\n")
    header = ("goal", "setpoints", "plan ms", "plan us/setpoint", "IK us/setpoint",
              "plain DLS us/setpoint", "plain DLS ms", "target met")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for method, turn in (("quintic", 0.0), ("lspb", 0.0), ("quintic", np.radians(30))):
        goal = (p0 + [LENGTH, 0.0, 0.0],
                pinocchio.Quaternion(r0 @ pinocchio.exp3(np.array([0.0, 0.0, turn]))).coeffs())
        settings = CartesianSettings(interpolator=method)

        def planned():
            return plan_cartesian_goal(panda, None, panda.home, [goal], [DURATION],
                                       settings=settings, sample_period=1.0 / RATE_HZ)

        trajectory = planned()
        assert trajectory.time_scale == 1.0, "the line should fit its 2 s"
        count = len(trajectory.times)
        ik_seconds.clear()
        plan_time, plan_min = median_and_min(planned, args.repeat)
        ik_time = statistics.median(ik_seconds)
        targets = cartesian._Arm(panda, None, "", "").to_world(trajectory.target_positions,
                                                               trajectory.target_rotations)
        tolerances = (settings.ik_position_tolerance, settings.ik_orientation_tolerance)
        plain_time, plain_min = median_and_min(lambda: plain_dls(panda, panda.home, *targets,
                                                              tolerances), args.repeat)
        per_setpoint = plan_time / count * 1e6
        met = per_setpoint <= TARGET_US_PER_SETPOINT and plan_time * 1e3 <= TARGET_MS_PER_PLAN
        name = f"{method}, {np.degrees(turn):.0f} deg turn"
        print(f"| {name} | {count} | {plan_time * 1e3:.1f} ({plan_min * 1e3:.1f}) | "
              f"{per_setpoint:.1f} | {ik_time / count * 1e6:.1f} | "
              f"{plain_time / count * 1e6:.1f} | {plain_time * 1e3:.1f} ({plain_min * 1e3:.1f}) | "
              f"{'yes' if met else 'no'} |")
    cartesian._solve_samples = solve_samples


if __name__ == "__main__":
    main()
