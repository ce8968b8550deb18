"""Position / velocity / acceleration figures like the lecture's (matplotlib, no display needed)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
import numpy as np  # noqa: E402


def plot_profiles(path, t, q, qd, qdd, title, labels, unit="rad", knot_times=None,
                  max_velocity=None, max_acceleration=None):
    """Three stacked plots against time t (K,) seconds: q, qd, qdd (K, J), one line per joint.

    knot_times (N,): vertical markers; max_velocity / max_acceleration (J,): dashed limit lines.
    Writes a PNG to `path`.
    """
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    rows = ((q, f"Position [{unit}]", None), (qd, f"Velocity [{unit}/s]", max_velocity),
            (qdd, f"Acceleration [{unit}/s²]", max_acceleration))
    for ax, (values, ylabel, limit) in zip(axes, rows):
        for k, label in enumerate(labels):
            line, = ax.plot(t, values[:, k], label=label)
            if limit is not None and np.isfinite(limit[k]):
                for sign in (1, -1):
                    ax.axhline(sign * limit[k], color=line.get_color(), ls="--", lw=0.8)
        for knot in () if knot_times is None else knot_times:
            ax.axvline(knot, color="0.6", lw=0.6, ls=":")
        ax.set_ylabel(ylabel)
        ax.grid(True)
    axes[0].set_title(title)
    if len(labels) > 1:
        axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("Time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
