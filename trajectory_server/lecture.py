"""The lecture's worked examples, planned with `plan()`, printed as tables and plotted.

Degrees and seconds here, as in the lecture (the core works in any consistent units).
"""

from pathlib import Path

import numpy as np

from . import lspb
from .interpolation import plan
from .plotting import plot_profiles


def examples():
    """(name, title, trajectory) of each worked example."""
    return [
        ("cubic", "Cubic 15° → 75° in 3 s (rest to rest)",
         plan([15, 75], [0, 3], method="cubic")),
        ("spline", "Cubic spline 15° → 75° → 15°, 1.5 s each, continuous acceleration",
         plan([15, 75, 15], [0, 1.5, 3], method="spline")),
        ("quintic", "Quintic 15° → 75° in 3 s (rest to rest)",
         plan([15, 75], [0, 3], method="quintic")),
        ("lspb_high", "LSPB 15° → 75° in 3 s, |a| = 50°/s² (high acceleration)",
         plan([15, 75], [0, 3], method="lspb", blend_acceleration=50)),
        ("lspb_low", "LSPB 15° → 75° in 3 s, |a| = 30°/s² (low acceleration)",
         plan([15, 75], [0, 3], method="lspb", blend_acceleration=30)),
        ("lspb_multi", "LSPB through 10°, 35°, 25°, 10° (2, 1, 3 s), |a| = 50°/s²",
         plan([10, 35, 25, 10], [0, 2, 3, 6], method="lspb", blend_acceleration=50)),
        ("lspb_pass_through", "LSPB with pseudo via points: exactly through 35° and 25°",
         plan([10, 35, 25, 10], [0, 2, 3, 6], method="lspb", blend_acceleration=50,
              pass_through=True)),
        ("non_normalized", "Non-normalized: α 20° → 40°, β 30° → 80°, 10°/s each",
         plan([[20, 30], [40, 80]], method="linear", max_velocity=10, synchronize=False)),
        ("normalized", "Normalized: α and β start and stop together",
         plan([[20, 30], [40, 80]], method="linear", max_velocity=10)),
    ]


def _table(header, rows):
    widths = [max(len(str(x)) for x in column) for column in zip(header, *rows)]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([line.format(*header), line.format(*("-" * w for w in widths))]
                     + [line.format(*row) for row in rows])


def report(out_dir):
    """Print the examples' tables, write one PNG each into out_dir; return the PNG paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = examples()
    rows = []
    for name, title, traj in cases:
        rows.append((name, traj.method, f"{traj.duration:.6g}",
                     " ".join(f"{v:.6g}" for v in traj.peak_velocity),
                     " ".join(f"{a:.6g}" for a in traj.peak_acceleration), title))
    print(_table(("example", "method", "duration [s]", "peak |v| [°/s]", "peak |a| [°/s²]",
                  "what"), rows))

    cubic = dict((n, t) for n, _, t in cases)["cubic"]
    print("\nCubic 15° → 75° in 3 s: coefficients a0..a3 =",
          ", ".join(f"{c:.6g}" for c in cubic.polynomials(0)[1][0]),
          "(the lecture rounds a3 = -40/9 to -4.44)")
    times = np.array([0, 1, 1.5, 2, 3])
    q, qd, qdd = cubic.sample(times)
    print(_table(("t [s]", "θ [°]", "θ' [°/s]", "θ'' [°/s²]"),
                 [(f"{t:g}", f"{p:.6f}", f"{v:.6f}", f"{a:.6f}")
                  for t, p, v, a in zip(times, q[:, 0], qd[:, 0], qdd[:, 0])]))

    b = lspb.blends(np.array([[10.0], [35], [25], [10]]), np.array([[2.0], [1], [3]]), 50.0)
    print("\nMulti-segment LSPB (10°, 35°, 25°, 10°; 2, 1, 3 s; |a| = 50°/s²). The lecture prints"
          "\nt12 = 1.489 s and t23 = 0.708 s because it used t2 = 0.486 s; its own formula gives"
          " 0.468 s:")
    print(_table(("knot / segment", "blend time [s]", "blend accel [°/s²]", "slope [°/s]",
                  "linear time [s]"),
                 [(f"{k + 1}" + (f" / {k + 1}{k + 2}" if k < 3 else ""),
                   f"{b.blend_times[k, 0]:.6f}", f"{b.accelerations[k, 0]:+g}",
                   f"{b.velocities[k, 0]:.6f}" if k < 3 else "",
                   f"{b.linear_times[k, 0]:.6f}" if k < 3 else "") for k in range(4)]))

    paths = []
    for name, title, traj in cases:
        t = np.linspace(0, traj.duration, 601)
        q, qd, qdd = traj.sample(t)
        labels = ["α", "β"] if traj.knot_positions.shape[1] == 2 else ["θ"]
        path = out_dir / f"lecture_{name}.png"
        plot_profiles(path, t, q, qd, qdd, title, labels, unit="°",
                      knot_times=np.unique(traj.knot_times))
        paths.append(path)
    print(f"\nwrote {len(paths)} plots to {out_dir}/ (lecture_*.png)")
    return paths
