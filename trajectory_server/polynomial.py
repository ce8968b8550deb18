"""Polynomial segments: the lecture's cubic and quintic coefficients, knot velocities, exact peaks,
and a piecewise polynomial that samples position, velocity and acceleration together.

Coefficients are ascending powers of the local time ``t - t_start`` of their segment, in radians
and seconds: ``c[..., k]`` multiplies ``(t - t_start)**k``. Arrays broadcast over segments and
joints. numpy and scipy only; no ROS imports.
"""

import numpy as np
from scipy.linalg import solve_banded


def cubic_coefficients(q0, q1, v0, v1, h):
    """Cubic with position and velocity at both ends (lecture, "cubic polynomials with via points").

    a0 = q0, a1 = v0, a2 = 3/h^2 (q1 - q0) - (2 v0 + v1)/h, a3 = -2/h^3 (q1 - q0) + (v0 + v1)/h^2.
    Returns an array (..., 4).
    """
    dq = q1 - q0
    return np.stack([
        q0 + 0.0 * h,
        v0 + 0.0 * h,
        3.0 * dq / h**2 - (2.0 * v0 + v1) / h,
        -2.0 * dq / h**3 + (v0 + v1) / h**2,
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
    return np.stack([
        q0 + 0.0 * h,
        v0 + 0.0 * h,
        acc0 / 2.0 + 0.0 * h,
        (20.0 * dq - (8.0 * v1 + 12.0 * v0) * h - (3.0 * acc0 - acc1) * h**2) / (2.0 * h**3),
        (-30.0 * dq + (14.0 * v1 + 16.0 * v0) * h + (3.0 * acc0 - 2.0 * acc1) * h**2) / (2.0 * h**4),
        (12.0 * dq - (6.0 * v1 + 6.0 * v0) * h - (acc0 - acc1) * h**2) / (2.0 * h**5),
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


def _cubic_roots(b0, b1, b2, b3):
    """The three roots (complex) of b3 x^3 + b2 x^2 + b1 x + b0, b3 != 0, by Cardano's formula."""
    b, c, d = b2 / b3, b1 / b3, b0 / b3
    p = c - b * b / 3.0
    q = 2.0 * b**3 / 27.0 - b * c / 3.0 + d
    root = np.sqrt(np.asarray(q * q / 4.0 + p**3 / 27.0, dtype=complex))
    # Of -q/2 +- root take the one of larger magnitude: no cancellation, and u = 0 only if p = q = 0.
    w = np.where(np.real(np.conj(root) * q) > 0, -q / 2.0 - root, -q / 2.0 + root)
    u = np.where(w == 0, 0.0, np.exp(np.log(np.where(w == 0, 1.0, w)) / 3.0))
    unity = np.exp(2j * np.pi * np.arange(3) / 3.0)
    uk = u[..., None] * unity
    safe = np.where(uk == 0, 1.0, uk)
    x = np.where(uk == 0, 0.0, uk - p[..., None] / (3.0 * safe))
    return x - b[..., None] / 3.0


def _roots_in_unit_interval(b):
    """Real roots in (0, 1) of polynomials with ascending coefficients b (S, n+1), n <= 3.

    Returns (S, n) with NaN where there is no root. The degree of each row is taken as its
    highest coefficient above 1e-12 of its largest: a smaller term changes the polynomial by less
    than that on [0, 1], so at an extremum (where these roots are used) the value is unchanged to
    second order. Lines and quadratics are solved in real arithmetic, cubics by Cardano.
    """
    s, n1 = b.shape
    n = n1 - 1
    b = b / np.maximum(np.abs(b).max(axis=1, keepdims=True), 1e-300)
    significant = np.abs(b) > 1e-12
    degree = n - np.argmax(significant[:, ::-1], axis=1)
    roots = np.full((s, n), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        rows = degree == 1
        roots[rows, 0] = -b[rows, 0] / b[rows, 1]
        if n >= 2:
            rows = degree == 2
            c0, c1, c2 = b[rows, 0], b[rows, 1], b[rows, 2]
            disc = c1 * c1 - 4.0 * c0 * c2
            big = -0.5 * (c1 + np.where(c1 >= 0, 1.0, -1.0) * np.sqrt(np.maximum(disc, 0.0)))
            real = disc >= 0
            roots[rows, 0] = np.where(real, big / c2, np.nan)
            roots[rows, 1] = np.where(real & (big != 0), c0 / big, np.nan)
        if n == 3 and np.any(degree == 3):
            rows = degree == 3
            z = _cubic_roots(b[rows, 0], b[rows, 1], b[rows, 2], b[rows, 3])
            x = np.where(np.abs(z.imag) <= 1e-7 * (1.0 + np.abs(z.real)), z.real, np.nan)
            poly, slope = b[rows, None, :], derivative(b[rows])[:, None, :]
            for _ in range(2):  # Newton polish of the near-real roots
                d = evaluate(slope, x)
                x = x - np.where(d != 0, evaluate(poly, x) / np.where(d != 0, d, 1.0), 0.0)
            roots[rows] = x
    return np.where((roots > 0.0) & (roots < 1.0), roots, np.nan)


def peak_abs(coeffs, h):
    """Exact max |p(t)| on [0, h] of polynomials of degree <= 4, ascending coefficients (..., D+1).

    The peak is at an end or at a real root of p' (degree <= 3, solved in closed form).
    Returns (...).
    """
    shape = coeffs.shape[:-1]
    if coeffs.shape[-1] == 0:  # the derivative of a constant
        return np.zeros(shape)
    c = coeffs.reshape(-1, coeffs.shape[-1])
    hh = np.broadcast_to(h, shape).reshape(-1)
    ends = np.maximum(np.abs(c[:, 0]), np.abs(evaluate(c, hh)))
    if c.shape[-1] <= 2:
        return ends.reshape(shape)
    scaled = c * hh[:, None] ** np.arange(c.shape[-1])   # p(h x), x in [0, 1]
    x = _roots_in_unit_interval(derivative(scaled))
    inner = np.abs(evaluate(scaled[:, None, :], x))
    peak = np.fmax(ends, np.nanmax(np.where(np.isnan(x), -np.inf, inner), axis=1))
    return peak.reshape(shape)


def shift_origin(coeffs, offset):
    """Coefficients (..., D+1) of p(offset + s) in powers of s (Taylor shift by Horner's scheme)."""
    c = np.array(coeffs, dtype=float)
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
        velocity = np.concatenate([derivative(position), np.zeros((m, j, 1))], axis=-1)
        acceleration = np.concatenate([derivative(derivative(position)), np.zeros((m, j, 2))],
                                      axis=-1)[..., :d1]
        # (M, D+1, 3J): the powers of dt run down the rows; p, v, a of each joint across.
        packed = np.concatenate([position, velocity, acceleration], axis=1).transpose(0, 2, 1)
        self._packed = np.ascontiguousarray(packed)
        self._hold = np.concatenate([final_positions, np.zeros(2 * j)])

    @classmethod
    def from_joints(cls, joint_breaks, joint_position, final_positions):
        """Merge joints with breakpoints of their own, [(M_j+1,)] and [(M_j, D+1)], onto the union
        of the breakpoints. A joint holds its final position after its own last break."""
        if all(len(b) == len(joint_breaks[0]) and np.array_equal(b, joint_breaks[0])
               for b in joint_breaks):
            return cls(joint_breaks[0], np.stack(joint_position, axis=1), final_positions)
        breaks = np.unique(np.concatenate(joint_breaks))
        start = breaks[:-1]
        columns = []
        for b, c, q_final in zip(joint_breaks, joint_position, final_positions):
            m = np.clip(np.searchsorted(b, start, side="right") - 1, 0, len(c) - 1)
            shifted = shift_origin(c[m], start - b[m])
            hold = np.zeros(c.shape[-1])
            hold[0] = q_final
            columns.append(np.where((start >= b[-1])[:, None], hold, shifted))
        return cls(breaks, np.stack(columns, axis=1), final_positions)

    @property
    def end_time(self):
        return self.breaks[-1]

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
