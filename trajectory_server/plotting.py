"""Position / velocity / acceleration figures like the lecture's (matplotlib, no display needed)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the headless backend)
import numpy as np  # noqa: E402

from .messages import key_values, stamp_ns  # noqa: E402


def plot_profiles(path, t, q, qd, qdd, title, labels, unit="rad", knot_times=None,
                  max_velocity=None, max_acceleration=None, jerk=None, max_jerk=None,
                  extra_rows=()):
    """Stacked plots against time t (K,) seconds: q, qd, qdd (K, J), one line per joint, and
    the jerk (K, J) if given.

    knot_times (N,): vertical markers; max_velocity / max_acceleration / max_jerk (J,): dashed
    limit lines at +- the limit; extra_rows: more (values (K, n), y label, line labels, limits
    (n,) or None) rows below, such as a Cartesian goal's tip path and speed (their limits drawn
    on the positive side only). Writes a PNG to `path`.
    """
    rows = [(q, f"Position [{unit}]", labels, None),
            (qd, f"Velocity [{unit}/s]", labels, max_velocity),
            (qdd, f"Acceleration [{unit}/s²]", labels, max_acceleration)]
    if jerk is not None:
        rows.append((jerk, f"Jerk [{unit}/s³]", labels, max_jerk))
    joint_rows = len(rows)  # limits +- (a speed's or a tip path's: positive only)
    rows += extra_rows
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(8, 2.3 * len(rows) + 0.2))
    for row, (ax, (values, ylabel, names, limit)) in enumerate(zip(axes, rows)):
        for k, label in enumerate(names):
            line, = ax.plot(t, values[:, k], label=label)
            if limit is not None and np.isfinite(limit[k]):
                for sign in (1, -1) if row < joint_rows else (1,):
                    ax.axhline(sign * limit[k], color=line.get_color(), ls="--", lw=0.8)
        for knot in () if knot_times is None else knot_times:
            ax.axvline(knot, color="0.6", lw=0.6, ls=":")
        ax.set_ylabel(ylabel)
        ax.grid(True)
    axes[0].set_title(title)
    for ax, (_, _, names, _) in zip(axes, rows):
        if len(names) > 1 and (ax is axes[0] or names is not labels):
            ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("Time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def second_differences(values, t):
    """(K, J): 2 (values[i+1] - values[i]) / (t[i+1] - t[i]) - (same for i-1, i)) / (t[i+1] -
    t[i-1]), the second divided difference that `check` takes (of the velocities: the jerk, a
    weighted mean of it over [t[i-1], t[i+1]]); NaN at the ends and where stamps repeat."""
    out = np.full(values.shape, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.diff(values, axis=0) / np.diff(t)[:, None]
        out[1:-1] = 2 * np.diff(slope, axis=0) / (t[2:] - t[:-2])[:, None]
    out[~np.isfinite(out)] = np.nan
    return out


def plot_recording(recording, path):
    """A recording's setpoints: each joint's position, velocity (recorded), acceleration (finite
    differences of the velocity) and jerk (its second differences) against time, goal starts
    and the recorded limits (max_jerk bounds jerk_limited goals only)."""
    setpoints = recording.on("/joint_setpoints")
    if not setpoints:
        raise ValueError(f"{recording.path}: no setpoints recorded")
    messages = [m.message for m in setpoints]
    stamps = np.array([stamp_ns(m.header.stamp) for m in messages])
    t = (stamps - stamps[0]) * 1e-9
    q = np.array([m.position for m in messages])
    qd = np.array([m.velocity for m in messages])
    qdd = np.gradient(qd, t, axis=0) if len(t) > 1 else np.zeros_like(qd)
    starts = []
    for m in recording.on("/status"):
        values = key_values(m.message)
        if values.get("event") == "accepted" and values.get("start"):
            starts.append(float(values["start"]) - stamps[0] * 1e-9)
    parameters = recording.parameters

    def limit(name, scaling=None):
        value = parameters.get(name)
        scale = (parameters.get(scaling) or 1.0) if scaling else 1.0
        return None if not value else np.array(value, dtype=float) * scale

    plot_profiles(path, t, q, qd, qdd, f"{recording.path.name}: setpoints",
                  list(messages[0].name), knot_times=starts,
                  max_velocity=limit("max_velocity", "velocity_scaling"),
                  max_acceleration=limit("max_acceleration", "acceleration_scaling"),
                  jerk=second_differences(qd, t), max_jerk=limit("max_jerk"),
                  extra_rows=_tip_rows(recording, messages, t, q)
                  + _tracking_rows(recording, messages, stamps, q))


def _tracking_rows(recording, messages, stamps, q):
    """For a recording with robot feedback (the node's joint_states_topic): the tracking error,
    each measured position minus the setpoint in force when it was measured (the last one
    stamped at or before it), at the setpoints' times."""
    topic = recording.parameters.get("joint_states_topic")
    measured = recording.on(topic) if topic else []
    if not measured:
        return ()
    names = list(messages[0].name)
    error = np.full_like(q, np.nan)
    for m in measured:
        state = m.message
        if not set(names) <= set(state.name):
            continue
        at = np.searchsorted(stamps, stamp_ns(state.header.stamp), side="right") - 1
        if at >= 0:
            order = [list(state.name).index(n) for n in names]
            error[at] = np.array(state.position)[order] - q[at]
    return ((error, "Tracking error [rad]", names, None),)


def _tip_rows(recording, messages, t, q):
    """For a recording with Cartesian goals: the tip path (x, y, z in the model's root frame)
    and the tip speed, from forward kinematics of the setpoints with the recorded robot."""
    if not (recording.on("/cartesian_trajectory") or recording.on("/pose_goal")):
        return ()
    from .cartesian import tip_pose
    from .robot import load_robot
    parameters = recording.parameters
    robot = load_robot(parameters.get("robot") or "panda")
    index = [robot.joint_names.index(n) for n in messages[0].name]
    frame = parameters.get("tip_frame") or ""
    tip = np.array([tip_pose(robot, positions, frame, joint_index=index)[0] for positions in q])
    speed = np.linalg.norm(np.gradient(tip, t, axis=0), axis=1)[:, None]
    limit = parameters.get("max_linear_velocity")
    return ((tip, "Tip position [m]", ["x", "y", "z"], None),
            (speed, "Tip speed [m/s]", ["speed"], None if limit is None else [float(limit)]))


def plot_comparison(positions, times, path, max_velocity, max_acceleration, labels,
                    blend_acceleration=None, max_jerk=None):
    """The same goal planned with every interpolator, side by side: a column each, position,
    velocity, acceleration and jerk (differences of the acceleration samples: a step shows as
    a spike as high as the sampling makes it) in rows. positions (N, J) rad from the start,
    times (N,) s or None (from the limits); limits (J,): rad/s, rad/s^2, rad/s^3 (max_jerk
    for jerk_limited, and the jerk row's limit lines, which only jerk_limited keeps)."""
    from .interpolation import METHODS, TrajectoryError, plan

    names = ("Position [rad]", "Velocity [rad/s]", "Acceleration [rad/s²]", "Jerk [rad/s³]")
    fig, axes = plt.subplots(len(names), len(METHODS), sharex="col", sharey="row",
                             figsize=(3.2 * len(METHODS), 9), squeeze=False)
    for column, method in enumerate(METHODS):
        top = axes[0, column]
        try:
            traj = plan(positions, times, method=method, max_velocity=max_velocity,
                        max_acceleration=max_acceleration,
                        blend_acceleration=blend_acceleration if method == "lspb" else None,
                        max_jerk=max_jerk if method == "jerk_limited" else None)
        except TrajectoryError as error:
            top.set_title(f"{method}: not possible")
            top.text(0.02, 0.5, str(error), wrap=True, fontsize="x-small",
                     transform=top.transAxes)
            continue
        t = np.linspace(0, traj.duration, 801)
        q, qd, qdd = traj.sample(t)
        for row, values in enumerate((q, qd, qdd, np.gradient(qdd, t, axis=0))):
            for k, label in enumerate(labels):
                axes[row, column].plot(t, values[:, k], label=label)
            axes[row, column].grid(True)
        top.set_title(f"{method} ({traj.duration:.3g} s)")
    if max_jerk is not None:
        bound = 1.5 * float(np.max(max_jerk))  # the spikes of acceleration steps go beyond
        axes[-1, 0].set_ylim(-bound, bound)
        for ax in axes[-1]:
            for limit in np.unique(max_jerk):
                for sign in (1, -1):
                    ax.axhline(sign * limit, color="0.3", ls="--", lw=0.8)
    for row, name in enumerate(names):
        axes[row, 0].set_ylabel(name)
    for ax in axes[-1]:
        ax.set_xlabel("Time [s]")
    if len(labels) > 1:
        axes[0, 0].legend(fontsize="x-small")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
