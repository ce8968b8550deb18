"""Linear segments with parabolic blends (LSPB), as the lecture derives them.

Radians and seconds. Arrays are (knots or segments, joints). numpy only; no ROS imports.
"""

import math
from dataclasses import dataclass

import numpy as np

from .errors import TrajectoryError

PSEUDO_VIA_FRACTION = 0.25
"""Pseudo via points sit this fraction of the shorter neighbouring segment before and after the
waypoint they replace (see `pseudo_via_points`)."""


_FIRST_LAST_SIGNS = np.array([[1.0], [-1.0]])


@dataclass(frozen=True)
class Blends:
    """The lecture's multi-segment quantities, per joint.

    accelerations (N, J): signed blend accelerations; blend_times (N, J): t_k, the duration of the
    blend at knot k; velocities (N-1, J): the slopes of the linear parts; linear_times (N-1, J):
    t_jk, the duration of each linear part. NaN marks a blend that is impossible (see `problems`).
    """

    accelerations: np.ndarray
    blend_times: np.ndarray
    velocities: np.ndarray
    linear_times: np.ndarray


def blends(positions, durations, acceleration, start_velocity=None):
    """Blend times, slopes and linear times for knots (N, J), durations (N-1, J) and
    |acceleration| (J,).

    start_velocity (J,): the first blend starts from it instead of from rest (N >= 3; see below).

    Two knots (lecture, single segment): t_b = T/2 - sqrt(a^2 T^2 - 4 a |dq|) / (2a), the blends
    taking the sign of dq, so that 75 -> 15 works as 15 -> 75 does; a^2 T^2 - 4 a |dq| below 0
    by rounding alone (a relative 1e-12) is the triangular move, t_b = T/2. Computed as
    t_b = 2|dq|/a / (T + sqrt(a^2 T^2 - 4 a |dq|) / a), the same without cancelling T/2 against
    the root: short blends (a T^2 >> |dq|) lost a relative eps a T^2 / |dq| of the slope, and
    with it the end position (1e-7 rad at 1e6 rad/s^2 over 100 s). The end blends (below)
    likewise.
    More knots (lecture, several segments):
      first:    a_1 = SGN(q_2 - q_1)|a|,  t_1 = t_d12 - sqrt(t_d12^2 - 2 (q_2 - q_1)/a_1),
                v_12 = (q_2 - q_1) / (t_d12 - t_1/2),  t_12 = t_d12 - t_1 - t_2/2;
                from a start velocity v_0 the same derivation (the line still passes through
                q_2 at t_d12) gives, with e = q_2 - q_1 - v_0 t_d12: a_1 = SGN(e)|a|,
                t_1 = t_d12 - sqrt(t_d12^2 - 2 e/a_1), v_12 = v_0 + a_1 t_1;
      interior: v_jk = (q_k - q_j)/t_djk,  a_k = SGN(v_kl - v_jk)|a|,  t_k = (v_kl - v_jk)/a_k,
                t_jk = t_djk - (t_j + t_k)/2;
      last:     a_n = SGN(q_{n-1} - q_n)|a|,  t_n = t_d - sqrt(t_d^2 + 2 (q_n - q_{n-1})/a_n),
                v = (q_n - q_{n-1}) / (t_d - t_n/2),  t_(n-1)n = t_d - t_n - t_{n-1}/2.
    """
    q = np.asarray(positions, dtype=float)
    td = np.asarray(durations, dtype=float)
    a = np.asarray(acceleration, dtype=float)
    dq = q[1:] - q[:-1]
    n = q.shape[0]
    v0 = np.zeros(q.shape[1]) if start_velocity is None else start_velocity
    if n == 2 and np.any(v0 != 0):
        raise ValueError("a start velocity needs at least 3 knots (add a midpoint)")
    with np.errstate(invalid="ignore", divide="ignore"):
        if n == 2:
            T, d = td[0], np.abs(dq[0])
            reach = a * a * T * T
            discriminant = reach - 4 * a * d
            # Within rounding of 0 (T = 2 sqrt(|dq| / a), the triangular move that times from
            # the limits give) the blends meet at T/2: t_b = T/2 exactly, not NaN.
            rounding = (discriminant < 0) & (discriminant >= -1e-12 * reach)
            np.copyto(discriminant, 0.0, where=rounding)
            tb = np.where(discriminant == 0, T / 2, 2 * d / a / (T + np.sqrt(discriminant) / a))
            tb = np.where(d > 0, tb, 0.0)
            sign = np.sign(dq[0])
            return Blends(accelerations=np.stack([sign * a, -sign * a]),
                          blend_times=np.stack([tb, tb]),
                          velocities=(sign * a * tb)[None],
                          linear_times=(T - 2 * tb)[None])
        velocities = dq / td
        acc = np.empty_like(q)
        tk = np.empty_like(q)
        # Rows [::n - 1] of the knots and [::n - 2] of the segments are the first and the last.
        td_ends = td[::n - 2]
        excess = dq[::n - 2] * _FIRST_LAST_SIGNS  # q_2 - q_1, q_{n-1} - q_n
        excess[0] -= v0 * td_ends[0]  # what the first blend must add to coasting at v_0
        acc[::n - 1] = acc_ends = np.sign(excess) * a
        tk[::n - 1] = tk_ends = _end_blend_time(td_ends, excess, a)
        half_ends = tk_ends * 0.5
        velocities[0] = v0 + acc_ends[0] * tk_ends[0]
        velocities[-1] = np.where(tk_ends[1] > 0, dq[-1] / (td_ends[1] - half_ends[1]), 0.0)
        change = velocities[1:] - velocities[:-1]
        np.multiply(np.sign(change), a, out=acc[1:-1])
        np.divide(np.abs(change), a, out=tk[1:-1])  # (v_kl - v_jk) / a_k: 0 where v_kl = v_jk
    linear = td - (tk[:-1] + tk[1:]) * 0.5
    first_last = linear[::n - 2]
    np.subtract(first_last, half_ends, out=first_last)
    return Blends(accelerations=acc, blend_times=tk, velocities=velocities, linear_times=linear)


def _end_blend_time(td, dq, a):
    """t = t_d - sqrt(t_d^2 - 2 dq / a_1) with a_1 = SGN(dq)|a|, so 2 dq / a_1 = 2|dq|/|a| (0 for
    dq = 0, whatever a): the first-segment formula, and with dq = q_{n-1} - q_n the last one's.
    Computed as 2|dq|/|a| / (t_d + sqrt(t_d^2 - 2|dq|/|a|)), without cancellation (see
    `blends`); NaN where t_d^2 < 2|dq|/|a| (impossible), as the root is."""
    span = 2 * np.abs(dq) / a
    return np.where(dq != 0, span / (td + np.sqrt(td * td - span)), 0.0)


def stretch_needed(b, durations, must_contain=None):
    """How much longer each segment would have to be for the blends to fit, (N-1, J), > 1 where
    they don't.

    An impossible first or last blend (t_d^2 < 2|dq|/|a|) counts as infinitely short. An overlap
    (negative linear time) needs the blends' share t_d - t_lin to fit in t_d; blend times shrink as
    the times stretch, so sqrt of that ratio is the factor to try. `must_contain` (bool (N-1,))
    marks the segments between pseudo via points, whose linear part must contain their midpoint.
    """
    share = durations - b.linear_times
    with np.errstate(invalid="ignore"):
        need = np.sqrt(np.where(durations > 0, share / durations, np.inf))
    if must_contain is not None:
        left, right = b.blend_times[:-1], b.blend_times[1:]
        half = np.maximum(left, right) / durations
        need = np.where(must_contain[:, None], np.fmax(need, np.sqrt(half)), need)
    return np.where(np.isnan(need), np.inf, need)  # NaN from a NaN (impossible) blend time


def problems(b, durations, must_contain=None):
    """The (segment, joint) pairs whose blends do not fit, as boolean (N-1, J)."""
    return stretch_needed(b, durations, must_contain) > 1.0 + 1e-12


def minimum_acceleration(positions, durations, joint, must_contain=None, start_velocity=None):
    """The smallest |acceleration| (to 1e-9 relative) with which every blend of `joint` fits,
    its first blend leaving from start_velocity (J,) if given (as in `blends`); inf where none
    that the blend formulas can compute does: the doubling stops there. The bisection stops,
    too, where no float lies between its ends; a joint that neither moves nor starts moving fits
    every acceleration above 0 (0 itself is no blend's): the smallest float, where it ends."""
    q, td = positions[:, [joint]], durations[:, [joint]]
    v0 = None if start_velocity is None else start_velocity[[joint]]
    if (q == q[0]).all() and (v0 is None or v0[0] == 0):
        return math.ulp(0.0)

    def fits(a):
        return not problems(blends(q, td, a, v0), td, must_contain).any()

    hi = 1.0
    while hi < np.inf and not fits(hi):
        hi *= 2.0
    lo = 0.0
    mid = 0.5 * hi
    while hi - lo > 1e-9 * hi and lo < mid < hi:
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
        mid = 0.5 * (lo + hi)
    return hi


def raise_if_infeasible(b, positions, durations, acceleration, must_contain=None,
                        start_velocity=None):
    """Raise TrajectoryError naming the first segment and joint whose blends do not fit, and the
    minimum acceleration that would make them fit (from start_velocity (J,), as b was made)."""
    bad = problems(b, durations, must_contain)
    if not bad.any():
        return
    segment, joint = (int(i) for i in np.argwhere(bad)[0])
    a = float(np.broadcast_to(acceleration, positions.shape[1:])[joint])
    needed = minimum_acceleration(positions, durations, joint, must_contain, start_velocity)
    first_or_last = segment in (0, len(durations) - 1) and np.isnan(
        b.blend_times[segment if segment == 0 else segment + 1, joint])
    what = "the end blend is impossible (t_d^2 < 2|dq|/|a|)" if first_or_last else \
        "the blends overlap (negative linear time)"
    raise TrajectoryError(
        f"blend_acceleration: segment {segment} (knots {segment}->{segment + 1}), joint {joint}: "
        f"|acceleration| {a:.6g} rad/s^2 is infeasible: {what}; the minimum that works for this "
        f"joint is {needed:.6g} rad/s^2",
        reason="infeasible_blend", field="blend_acceleration", index=segment, joint=joint,
        value=a, limit=needed)


def pseudo_via_points(positions, times, via_velocities):
    """Replace each interior waypoint q_i (reached at t_i) by two pseudo via points
    q_i -/+ v_i*delta at t_i -/+ delta, delta = PSEUDO_VIA_FRACTION * min(neighbouring durations).

    The straight line between them passes through q_i at t_i, the midpoint of their segment, so as
    long as their blends leave that midpoint on the linear part, the trajectory goes exactly
    through q_i at its own time t_i, with velocity v_i (the lecture's "pseudo via points").
    positions/times (N, J), via_velocities (N-2, J). Returns positions, times (2N-2, J) and the
    boolean (2N-3,) marking the segments that must contain their midpoint.
    """
    durations = np.diff(times, axis=0)
    delta = PSEUDO_VIA_FRACTION * np.minimum(durations[:-1], durations[1:])
    inner_q, inner_t = positions[1:-1], times[1:-1]
    new_q = np.stack([inner_q - via_velocities * delta, inner_q + via_velocities * delta], axis=1)
    new_t = np.stack([inner_t - delta, inner_t + delta], axis=1)
    j = positions.shape[1]
    q = np.concatenate([positions[:1], new_q.reshape(-1, j), positions[-1:]])
    t = np.concatenate([times[:1], new_t.reshape(-1, j), times[-1:]])
    must_contain = np.zeros(len(q) - 1, dtype=bool)
    must_contain[1::2] = True
    return q, t, must_contain


def midpoint_knots(positions, durations):
    """Two knots -> three, the middle one halfway in position and time: the multi-segment formulas
    then take a start velocity. At rest it gives the single-segment blends exactly (the two
    lines meet at the midpoint with equal slopes, so the middle blend is empty)."""
    q = np.stack([positions[0], 0.5 * (positions[0] + positions[1]), positions[1]])
    return q, np.repeat(0.5 * durations, 2, axis=0)


def fastest_from_state(distance, speed, v_max, acceleration):
    """Seconds of the fastest move over distance d >= 0 (J,) rad that starts at speed u (J,)
    rad/s toward the target (0 <= u <= v_max, u^2 <= 2 a d: it can stop in time) and ends at
    rest, under |v| <= v_max and |a| <= acceleration a: the trapezoid (or triangle) from that
    velocity, the reference of LSPB from a moving state.

    Accelerate from u to the peak vp, cruise, brake: the speed-up and the brake cover
    (vp^2 - u^2) / 2a + vp^2 / 2a, which is d at the triangle's peak sqrt(a d + u^2 / 2), so
    vp = min(v_max, sqrt(a d + u^2 / 2)) and T = (vp - u) / a + vp / a + (d - (vp^2 - u^2 / 2)
    / a) / vp, the last term the cruise (0 for the triangle). d = u = 0 takes 0 s, and so does
    a joint without either limit (both inf).
    """
    d, u, a = distance, speed, acceleration
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # 0 / 0: d = u = 0
        peak = np.minimum(v_max, np.sqrt(a * d + 0.5 * u * u))
        # (d - (vp^2 - u^2 / 2) / a) / vp, without squares that overflow
        cruise = np.maximum(d / peak - peak / a + 0.5 * (u / a) * (u / peak), 0.0)
    return np.where((peak > 0) & (peak < np.inf), (2.0 * peak - u) / a + cruise, 0.0)


def blends_from_state(positions, durations, acceleration, start_velocity):
    """The move of `fastest_from_state` between two knots (2, J) lasting durations (1, J or 1) s,
    at least its fastest: Blends (two knots) for `pieces`. Each joint leaves the first knot at
    start_velocity v0 (J,) rad/s, toward the second (u = SGN(dq) v0 >= 0, u^2 <= 2 a |dq|),
    blends to a cruise speed vc at |acceleration| a (J,), cruises, and brakes to rest at a.

    vc for duration T and distance d: from the distance, blend (vc + u) |vc - u| / 2a, cruise
    vc (T - |vc - u| / a - vc / a) and brake vc^2 / 2a,
      vc >= u:  vc^2 - (a T + u) vc + a d + u^2 / 2 = 0, the smaller root, written
                vc = (2 a d + u^2) / (a T + u + sqrt((a T + u)^2 - 4 a d - 2 u^2)),
      vc < u:   vc = (d - u^2 / 2a) / (T - u / a) (a braking first blend),
    which meet at vc = u, T = d / u + u / 2a. At the fastest T, vc is its peak (the root is
    double for the triangle: the discriminant is 0 up to rounding, clamped). Longer T give a
    slower cruise, down to vc -> 0: any T >= the fastest works, and every one is monotone.
    """
    dq = positions[1] - positions[0]
    sign = np.sign(dq)
    a, T = acceleration, durations[0]
    d, u = np.abs(dq), sign * start_velocity
    with np.errstate(invalid="ignore", divide="ignore"):  # u = 0: no braking branch
        speeding = T <= d / u + u / (2.0 * a)
        spread = a * T + u
        root = np.sqrt(np.maximum(spread * spread - 4.0 * a * d - 2.0 * u * u, 0.0))
        cruise = np.where(speeding, (2.0 * a * d + u * u) / (spread + root),
                          (d - u * u / (2.0 * a)) / (T - u / a))
        cruise = np.where(d > 0, cruise, 0.0)
        first, last = np.abs(cruise - u) / a, cruise / a
    return Blends(accelerations=np.stack([sign * np.sign(cruise - u), -sign]) * a,
                  blend_times=np.stack([first, last]), velocities=(sign * cruise)[None],
                  linear_times=np.maximum(T - first - last, 0.0)[None])


def pieces(b, q0, v0):
    """The blends and linear parts in time order as pieces of constant acceleration, from q0 at
    v0 (J,): breaks (J, 2N) and coefficients (2N-1, J, 3) p_k, v_k, a_k / 2 of each piece k.
    Each blend starts at the slope before it (v0 for the first) and each linear part runs at its
    slope v_jk (a blend's own end velocity, v_jk + a_k t_k, is the next slope up to rounding);
    positions sum p_(k+1) = p_k + v_k d_k + a_k d_k^2 / 2, so they are continuous exactly."""
    n, j = b.blend_times.shape
    d = np.empty((2 * n - 1, j))  # durations; < 0 only by rounding (larger overlaps fail)
    np.maximum(b.blend_times, 0.0, out=d[0::2])
    np.maximum(b.linear_times, 0.0, out=d[1::2])
    breaks = np.zeros((j, 2 * n))
    np.add.accumulate(d, axis=0, out=breaks[:, 1:].T)  # cumsum, without its wrapper
    coeffs = np.zeros((2 * n - 1, j, 3))
    p, v, half_a = coeffs[..., 0], coeffs[..., 1], coeffs[..., 2]
    a = np.where(b.blend_times > 0, b.accelerations, 0.0)
    np.multiply(0.5, a, out=half_a[0::2])
    v[0] = v0
    v[1::2] = v[2::2] = b.velocities  # the slopes v_jk of the linear parts, after each blend
    np.add.accumulate((v * d + half_a * d * d)[:-1], axis=0, out=p[1:])
    p += q0
    return breaks, coeffs
