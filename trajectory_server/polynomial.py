"""Polynomial segments: the lecture's cubic and quintic coefficients, knot velocities, exact peaks,
and a piecewise polynomial that samples position, velocity and acceleration together.

Coefficients are ascending powers of the local time ``t - t_start`` of their segment, in radians
and seconds: ``c[..., k]`` multiplies ``(t - t_start)**k``. Arrays broadcast over segments and
joints. numpy and scipy only; no ROS imports.
"""

from functools import lru_cache

import numpy as np
from scipy.linalg import solve_banded
from scipy.special import comb


def cubic_coefficients(q0, q1, v0, v1, h):
    """Cubic with position and velocity at both ends (lecture, "cubic polynomials with via points").

    a0 = q0, a1 = v0, a2 = 3/h^2 (q1 - q0) - (2 v0 + v1)/h, a3 = -2/h^3 (q1 - q0) + (v0 + v1)/h^2.
    Returns an array (..., 4).
    """
    dq = q1 - q0
    h2 = h * h
    return np.stack([
        q0 + 0.0 * h,
        v0 + 0.0 * h,
        3.0 * dq / h2 - (2.0 * v0 + v1) / h,
        -2.0 * dq / (h2 * h) + (v0 + v1) / h2,
    ], axis=-1)


def quintic_coefficients(q0, q1, v0, v1, acc0, acc1, h):
    """Quintic with position, velocity and acceleration at both ends (lecture, "quintic polynomials").

    a0 = q0, a1 = v0, a2 = acc0/2,
    a3 = (20 q1 - 20 q0 - (8 v1 + 12 v0) h - (3 acc0 - acc1) h^2) / (2 h^3),
    a4 = (30 q0 - 30 q1 + (14 v1 + 16 v0) h + (3 acc0 - 2 acc1) h^2) / (2 h^4),
    a5 = (12 q1 - 12 q0 - (6 v1 + 6 v0) h - (acc0 - acc1) h^2) / (2 h^5).
    Returns an array (..., 6).
    """
    dq = q1 - q0
    h2 = h * h
    h3 = h2 * h
    return np.stack([
        q0 + 0.0 * h,
        v0 + 0.0 * h,
        acc0 / 2.0 + 0.0 * h,
        (20.0 * dq - (8.0 * v1 + 12.0 * v0) * h - (3.0 * acc0 - acc1) * h2) / (2.0 * h3),
        (-30.0 * dq + (14.0 * v1 + 16.0 * v0) * h + (3.0 * acc0 - 2.0 * acc1) * h2) / (2.0 * h3 * h),
        (12.0 * dq - (6.0 * v1 + 6.0 * v0) * h - (acc0 - acc1) * h2) / (2.0 * h3 * h2),
    ], axis=-1)


def heuristic_via_velocities(positions, durations):
    """The lecture's automatic via velocities: join the knots by straight lines; where the slope
    changes sign (or either slope is 0) the via velocity is 0, else the mean of the two slopes.

    positions (N, J), durations (N-1, J). Returns the (N-2, J) velocities of the interior knots.
    """
    slopes = np.diff(positions, axis=0) / durations
    before, after = slopes[:-1], slopes[1:]
    same_sign = np.sign(before) * np.sign(after) > 0
    return np.where(same_sign, 0.5 * (before + after), 0.0)


def spline_via_velocities(positions, durations, v_start, v_end):
    """Interior knot velocities of the cubic spline with continuous acceleration (clamped ends).

    Equal acceleration at knot i of the cubic ending there (duration h_a, slope s_a) and of the cubic
    starting there (h_b, s_b) gives one tridiagonal row:
        h_b v_{i-1} + 2 (h_a + h_b) v_i + h_a v_{i+1} = 3 (s_a h_b + s_b h_a),
    the N-knot form of the lecture's two-segment example. Solved in O(N) with a banded solver.
    positions (N, J), durations (N-1, J) (the same for all joints or not), v_start/v_end (J,).
    Returns (N-2, J).
    """
    n = positions.shape[0] - 2
    slopes = np.diff(positions, axis=0) / durations
    h_a, h_b = durations[:-1], durations[1:]
    rhs = 3.0 * (slopes[:-1] * h_b + slopes[1:] * h_a)
    rhs[0] -= h_b[0] * v_start
    rhs[-1] -= h_a[-1] * v_end

    def solve(h, b):
        bands = np.zeros((3, n))
        bands[0, 1:] = h[:n - 1]             # coefficient of v_{i+1}: h_a of row i
        bands[1] = 2.0 * (h[:n] + h[1:n + 1])
        bands[2, :-1] = h[2:n + 1]           # coefficient of v_{i-1}: h_b of row i
        return solve_banded((1, 1), bands, b, check_finite=False)

    if np.all(durations == durations[:, :1]):
        return solve(durations[:, 0], rhs)
    return np.stack([solve(durations[:, j], rhs[:, j]) for j in range(positions.shape[1])], axis=1)


def derivative(coeffs):
    """Ascending coefficients (..., D+1) -> those of the derivative (..., D)."""
    return coeffs[..., 1:] * np.arange(1, coeffs.shape[-1])


def evaluate(coeffs, t):
    """Horner evaluation of ascending coefficients (..., D+1) at local times t (...)."""
    value = coeffs[..., -1] + 0.0 * t
    for k in range(coeffs.shape[-1] - 2, -1, -1):
        value = value * t + coeffs[..., k]
    return value


def _quadratic_roots(c0, c1, c2):
    """Real roots of c2 x^2 + c1 x + c0 (NaN where none), by the cancellation-free formula
    q = -(c1 + sgn(c1) sqrt(c1^2 - 4 c2 c0))/2, x = q/c2 and c0/q. As c2 -> 0 the first root
    runs off to infinity and the second tends to the linear root -c0/c1, so no degree test is
    needed. Returns (2, ...)."""
    disc = c1 * c1 - 4.0 * c2 * c0
    q = -0.5 * (c1 + np.copysign(np.sqrt(np.where(disc >= 0, disc, np.nan)), c1))
    return np.stack([q / c2, c0 / q])


def _cubic_roots(c0, c1, c2, c3):
    """Real roots of c3 x^3 + c2 x^2 + c1 x + c0, c3 != 0: (3, ...), NaN where fewer than three.

    Depressed to y^3 + p y + r (x = y - b/3): three real roots by the trigonometric form where
    4p^3 + 27r^2 < 0, else the one real root by Cardano's formula with real cube roots. A Newton
    step polishes them.
    """
    b, c, d = c2 / c3, c1 / c3, c0 / c3
    p = c - b * b / 3.0
    r = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d
    disc = r * r / 4.0 + p * p * p / 27.0
    three = disc < 0
    m = 2.0 * np.sqrt(np.where(three, -p / 3.0, 0.0))
    angle = np.arccos(np.clip(np.where(three, 3.0 * r / (p * m + (~three)), 0.0), -1.0, 1.0)) / 3.0
    x = m * np.cos(angle - _THIRDS)
    root = np.sqrt(np.where(three, 0.0, disc))
    x[0] = np.where(three, x[0], np.cbrt(-r / 2.0 + root) + np.cbrt(-r / 2.0 - root))
    x[1:, ~three] = np.nan
    x -= b / 3.0
    step = (((x + b) * x + c) * x + d) / ((3.0 * x + 2.0 * b) * x + c)  # Newton, by Horner
    return np.where(np.isfinite(step), x - step, x)


_THIRDS = 2.0 * np.pi / 3.0 * np.arange(3)[:, None]


def _stationary_points(b):
    """Where p' = 0 for p of degree 2..4 on [0, 1], ascending coefficients as planes (D+1, S):
    (D-1, S), each clipped into [0, 1] (0 where there is none: p(0) counts anyway).

    A vertex, the roots of a quadratic, or of a cubic, in closed form. A leading term of p' below
    1e-12 of its largest moves p by less than that on [0, 1] (and at an extremum its value only to
    second order): those rows are quadratics.
    """
    d = len(b) - 1
    slope = b[1:] * np.arange(1, d + 1)[:, None]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        if d == 2:
            x = -slope[:1] / slope[1]
        elif d == 3:
            x = _quadratic_roots(*slope)
        else:
            cubic = np.abs(slope[3]) > 1e-12 * np.abs(slope).max(axis=0)
            x = np.full((3, b.shape[1]), np.nan)
            x[:, cubic] = _cubic_roots(*slope[:, cubic])
            if not cubic.all():
                x[:2, ~cubic] = _quadratic_roots(*slope[:3, ~cubic])
    return np.fmin(np.fmax(x, 0.0), 1.0)  # fmax: NaN -> 0


def _unit_interval(coeffs, h):
    """Planes (D+1, S) of c_k h^k: the polynomials (..., D+1) on [0, h] in x = t/h on [0, 1]."""
    shape, d1 = coeffs.shape[:-1], coeffs.shape[-1]
    c = coeffs.reshape(-1, d1).T
    h = (h if np.shape(h) == shape else np.broadcast_to(h, shape)).reshape(-1)
    b = np.empty(c.shape)
    b[0] = c[0]
    power = h
    for k in range(1, d1):
        np.multiply(c[k], power, out=b[k])
        power = power * h
    return b


def peak_abs(coeffs, h):
    """Exact max |p(t)| on [0, h] of polynomials of degree <= 4, ascending coefficients (..., D+1).

    The peak is at an end or where p' = 0 inside, found in x = t/h on [0, 1] (coefficients
    c_k h^k) by `_stationary_points`. Returns (...).
    """
    shape = coeffs.shape[:-1]
    d = coeffs.shape[-1] - 1
    if d < 0:  # the derivative of a constant
        return np.zeros(shape)
    peak = np.maximum(np.abs(coeffs[..., 0]), np.abs(evaluate(coeffs, h))).reshape(-1)
    if d >= 2:
        b = _unit_interval(coeffs, h)
        x = _stationary_points(b)
        value = b[d] * x + b[d - 1]
        for k in range(d - 2, -1, -1):
            value = value * x + b[k]
        peak = np.maximum(peak, np.abs(value).max(axis=0))
    return peak.reshape(shape)


HULL_PIECES = 4
"""`peak_bounds` bounds each segment by the Bernstein coefficients of this many equal pieces."""


@lru_cache(maxsize=None)
def _hull_matrix(d):
    """(D+1, P (D+1)): ascending coefficients a_k of p(x) on [0, 1] @ it = the Bernstein
    coefficients of p on each of P = HULL_PIECES equal pieces [u, u + w], whose convex hull holds p
    there: max |p| <= max |b|, and the first and last of each piece are p(u) and p(u + w).

    On a piece, p(u + w y) = sum_k a'_k y^k with a'_k = sum_{m >= k} C(m, k) u^(m-k) w^k a_m, and
    its Bernstein coefficients are b_i = sum_{k <= i} C(i, k) / C(D, k) a'_k.
    """
    k, i = np.arange(d + 1)[:, None], np.arange(d + 1)
    bernstein = np.where(k <= i, comb(i, k) / comb(d, k), 0.0)
    w = 1.0 / HULL_PIECES
    return np.concatenate([
        np.where(k >= i, comb(k, i) * (piece * w) ** np.maximum(k - i, 0) * w ** i, 0.0) @ bernstein
        for piece in range(HULL_PIECES)], axis=1)


@lru_cache(maxsize=None)
def _piece_ends(d):
    """Rows of `_hull_matrix(d).T` that are values of p: the first and last of each piece."""
    return np.concatenate([np.arange(0, HULL_PIECES * (d + 1), d + 1),
                           np.arange(d, HULL_PIECES * (d + 1), d + 1)])


def peak_bounds(coeffs, h):
    """Bounds (upper, lower) on `peak_abs` of each segment, each (...), without solving.

    upper: the largest |Bernstein coefficient| on HULL_PIECES pieces of [0, h] (the convex hull
    holds p); lower: the largest |p| at the pieces' ends. Where they are equal the bound is the
    exact peak. Degree < 3: p' has a vertex at most, and solving is as cheap as bounding: the
    exact peak, twice. coeffs (..., D+1), h broadcastable to (...).
    """
    d = coeffs.shape[-1] - 1
    if d < 3:
        peak = peak_abs(coeffs, h)
        return peak, peak
    hull = np.abs(_hull_matrix(d).T @ _unit_interval(coeffs, h))  # (pieces (D+1), segments)
    shape = coeffs.shape[:-1]
    return hull.max(axis=0).reshape(shape), hull[_piece_ends(d)].max(axis=0).reshape(shape)


def shift_origin(coeffs, offset):
    """Coefficients (..., D+1) of p(offset + s) in powers of s (Taylor shift by Horner's scheme)."""
    c = np.array(coeffs, dtype=float)  # a copy in the same memory order
    x = np.asarray(offset, dtype=float)
    d = c.shape[-1] - 1
    for i in range(d):
        for k in range(d - 1, i - 1, -1):
            c[..., k] += x * c[..., k + 1]
    return c


class PiecewisePolynomial:
    """All joints of a trajectory on one set of breakpoints, sampled for position, velocity and
    acceleration together.

    breaks (M+1,) seconds from 0; position (M, J, D+1) ascending coefficients per segment and
    joint; final_positions (J,) the positions held exactly from the last break on.
    Velocity and acceleration coefficients are derived once, and all three are packed side by side
    so that one matrix product per segment evaluates them: [1, dt, ..., dt^D] @ packed[m].
    """

    def __init__(self, breaks, position, final_positions):
        m, j, d1 = position.shape
        self.breaks = np.asarray(breaks, dtype=float)
        self.position = position
        # (M, D+1, 3J): the powers of dt run down the rows; p, v, a of each joint across.
        packed = np.zeros((m, d1, 3, j))
        for k in range(d1):
            packed[:, k, 0] = position[:, :, k]
            if k >= 1:
                np.multiply(position[:, :, k], k, out=packed[:, k - 1, 1])
            if k >= 2:
                np.multiply(position[:, :, k], k * (k - 1), out=packed[:, k - 2, 2])
        self._packed = packed.reshape(m, d1, 3 * j)
        self._hold = np.concatenate([final_positions, np.zeros(2 * j)])

    @classmethod
    def from_joints(cls, joint_breaks, position, final_positions):
        """Joints with breakpoints of their own, joint_breaks (J, M+1) from 0 and position
        (M, J, D+1), merged onto the union of the breakpoints. A joint holds its final position
        after its own last break.

        One sort of all the breaks gives each one's place in the union; each piece is repeated over
        the merged segments it covers and re-expanded around their starts (`shift_origin`).
        """
        if (joint_breaks == joint_breaks[:1]).all():
            return cls(joint_breaks[0], position, final_positions)
        j, n = joint_breaks.shape
        every = joint_breaks.ravel()
        order = np.argsort(every, kind="stable")
        ordered = every[order]
        distinct = np.empty(len(every), dtype=bool)
        distinct[0] = True
        np.not_equal(ordered[1:], ordered[:-1], out=distinct[1:])
        breaks = ordered[distinct]
        place = np.empty(len(every), dtype=np.intp)  # of each joint's break in the union
        place[order] = np.cumsum(distinct) - 1
        place = place.reshape(j, n)
        covered = np.empty((j, n), dtype=np.intp)  # merged segments in each piece
        np.subtract(place[:, 1:], place[:, :-1], out=covered[:, :-1])
        np.subtract(len(breaks) - 1, place[:, -1], out=covered[:, -1])
        covered = covered.ravel()
        # Coefficient planes (D+1, J, pieces), a last piece per joint holding its final position
        # from its last break on.
        planes = np.zeros((position.shape[-1], j, n))
        planes[:, :, :-1] = position.transpose(2, 1, 0)
        planes[0, :, -1] = final_positions
        merged = np.repeat(planes.reshape(len(planes), -1), covered, axis=1)
        offset = np.tile(breaks[:-1], j) - np.repeat(every, covered)
        merged = shift_origin(merged.T, offset).T.reshape(len(planes), j, -1)
        return cls(breaks, merged.transpose(2, 1, 0), final_positions)

    def peaks(self):
        """Exact peaks of |velocity| and |acceleration| in each segment, each (M, J)."""
        h = np.diff(self.breaks)[:, None]
        velocity = derivative(self.position)
        return peak_abs(velocity, h), peak_abs(derivative(velocity), h)

    def sample(self, t):
        """(K,) seconds -> (K, 3, J): positions, velocities and accelerations."""
        breaks, packed = self.breaks, self._packed
        tc = np.clip(t, 0.0, breaks[-1])
        index = np.searchsorted(breaks, tc, side="right") - 1
        np.minimum(index, len(packed) - 1, out=index)
        powers = np.vander(tc - breaks[index], packed.shape[1], increasing=True)
        starts = np.flatnonzero(np.diff(index)) + 1
        if len(t) < 64 or len(starts) * 16 > len(t) or np.any(index[starts] < index[starts - 1]):
            out = np.einsum("kd,kdc->kc", powers, packed[index])
        else:  # sorted times, long runs in each segment: one small matrix product per run
            out = np.empty((len(t), packed.shape[2]))
            bounds = np.concatenate([[0], starts, [len(t)]])
            for lo, hi in zip(bounds[:-1], bounds[1:]):
                np.matmul(powers[lo:hi], packed[index[lo]], out=out[lo:hi])
        out[t >= breaks[-1]] = self._hold
        return out.reshape(len(t), 3, -1)
