"""Polynomial segments: the lecture's cubic and quintic coefficients, knot velocities, exact peaks,
and a piecewise polynomial that samples position, velocity and acceleration together.

Coefficients are ascending powers of the local time ``t - t_start`` of their segment, in radians
and seconds: ``c[..., k]`` multiplies ``(t - t_start)**k``. Arrays broadcast over segments and
joints. numpy and scipy only; no ROS imports.
"""

import math
from functools import cached_property, lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dgtsv
from scipy.special import comb


LONG = 1e50
"""s: segments longer than this have their coefficients from the unit form b_k / h^k, and their
bounds from c_k h^k, by k divisions or products (`time_coefficients`, `_unit_interval`), and a
PiecewisePolynomial whose breaks reach beyond it is evaluated by Horner's rule: h^5 and dt^5
would overflow, 1/h^5 underflow, the terms c_k dt^k do not. A brake at 1e-300 rad/s^2 lasts
1e300 s; a plan stretched to fit knot accelerations of 1e12 rad/s^2 under 1e-12 rad/s, 1e71 s.
Shorter ones take the powers, which are faster."""


_HERMITE = {  # unit-form coefficients b_0..b_D over the end values (see `hermite_segments`)
    3: np.array([[1, 0, 0, 0],
                 [0, 0, 1, 0],
                 [0, 3, -2, -1],
                 [0, -2, 1, 1]], dtype=float),
    5: np.array([[1, 0, 0, 0, 0, 0],
                 [0, 0, 1, 0, 0, 0],
                 [0, 0, 0, 0, 0.5, 0],
                 [0, 10, -6, -4, -1.5, 0.5],
                 [0, -15, 8, 7, 1.5, -1],
                 [0, 6, -3, -3, -0.5, 0.5]]),
}


def hermite_segments(degree, q, v, h, acc=None):
    """The segments between knots q (N, J) with velocities v (N, J) (and accelerations acc
    (N, J), quintic; None: 0) lasting h (N-1, J or 1) seconds, in unit form: planes (D+1, N-1, J)
    of b_k, where p = sum_k b_k x^k in x = (t - t_start) / h on [0, 1].

    b = _HERMITE[degree] @ (q0, q1 - q0, v0 h, v1 h, acc0 h^2, acc1 h^2) are the lecture's
    coefficients times h^k (a_k = b_k / h^k, `time_coefficients`):
    cubic (lecture, "cubic polynomials with via points"): a0 = q0, a1 = v0,
      a2 = 3/h^2 (q1 - q0) - (2 v0 + v1)/h, a3 = -2/h^3 (q1 - q0) + (v0 + v1)/h^2;
    quintic (lecture, "quintic polynomials"): a0 = q0, a1 = v0, a2 = acc0/2,
      a3 = (20 q1 - 20 q0 - (8 v1 + 12 v0) h - (3 acc0 - acc1) h^2) / (2 h^3),
      a4 = (30 q0 - 30 q1 + (14 v1 + 16 v0) h + (3 acc0 - 2 acc1) h^2) / (2 h^4),
      a5 = (12 q1 - 12 q0 - (6 v1 + 6 v0) h - (acc0 - acc1) h^2) / (2 h^5).
    In unit form a stretch of time by k is h -> k h alone: the path in x stays the same.
    """
    m, j = q.shape[0] - 1, q.shape[1]
    ends = np.empty((4 if acc is None else 6, m, j))
    ends[0] = q[:-1]
    np.subtract(q[1:], q[:-1], out=ends[1])
    np.multiply(v[:-1], h, out=ends[2])
    np.multiply(v[1:], h, out=ends[3])
    if acc is not None:
        h2 = h * h
        np.multiply(acc[:-1], h2, out=ends[4])
        np.multiply(acc[1:], h2, out=ends[5])
    matrix = _HERMITE[degree][:, :len(ends)]
    return (matrix @ ends.reshape(len(ends), -1)).reshape(degree + 1, m, j)


def time_coefficients(unit, h, v0=None, acc0=None):
    """Segments in unit form, planes (D+1, M, J) of b_k, lasting h (M, J or 1) seconds -> their
    ascending coefficients (M, J, D+1) in the local time t - t_start: a_k = b_k / h^k.

    v0 (M, J), acc0 (M, J) or None: the start velocities and accelerations the segments were
    made from, for a_1 = v0 and a_2 = acc0 / 2 exactly (b_1 / h and 2 b_2 / h^2 round).
    Segments beyond LONG seconds: b_k divided by h, k times (1/h^k alone may underflow).
    """
    planes = np.empty(unit.shape)
    planes[0] = unit[0]
    inverse = 1.0 / h
    long_segments = h.max() > LONG
    power = inverse  # 1/h^k, by repeated products (faster than numpy's pow)
    for k in range(1, len(unit)):
        if k == 1 and v0 is not None:
            planes[1] = v0
        elif k == 2 and acc0 is not None:
            np.multiply(acc0, 0.5, out=planes[2])
        elif long_segments:
            planes[k] = unit[k]
            for _ in range(k):
                planes[k] *= inverse
        else:
            np.multiply(unit[k], power, out=planes[k])
        if k + 1 < len(unit):
            power = power * inverse
    return planes.transpose(1, 2, 0)  # a view: the planes stay contiguous


def heuristic_via_velocities(positions, durations):
    """The lecture's automatic via velocities: join the knots by straight lines; where the slope
    changes sign (or either slope is 0) the via velocity is 0, else the mean of the two slopes.

    positions (N, J), durations (N-1, J). Returns the (N-2, J) velocities of the interior knots.
    """
    slopes = (positions[1:] - positions[:-1]) / durations
    before, after = slopes[:-1], slopes[1:]
    return np.where(before * after > 0, 0.5 * (before + after), 0.0)  # > 0: the same sign


def spline_via_velocities(positions, durations, v_start, v_end):
    """Interior knot velocities of the cubic spline with continuous acceleration (clamped ends).

    Equal acceleration at knot i of the cubic ending there (duration h_a, slope s_a) and of the
    cubic starting there (h_b, s_b) gives one tridiagonal row:
        h_b v_{i-1} + 2 (h_a + h_b) v_i + h_a v_{i+1} = 3 (s_a h_b + s_b h_a),
    the N-knot form of the lecture's two-segment example. Solved in O(N) by LAPACK's tridiagonal
    solver (gtsv; the rows are diagonally dominant, so never singular).
    positions (N, J), durations (N-1, J) (the same for all joints or not), v_start/v_end (J,).
    Returns (N-2, J).
    """
    n = positions.shape[0] - 2
    slopes = (positions[1:] - positions[:-1]) / durations
    h_a, h_b = durations[:-1], durations[1:]
    rhs = 3.0 * (slopes[:-1] * h_b + slopes[1:] * h_a)
    rhs[0] -= h_b[0] * v_start
    rhs[-1] -= h_a[-1] * v_end

    def solve(h, b):
        # The coefficients of v_{i-1} (h_b of row i) and of v_{i+1} (h_a of row i); the f2py
        # wrapper wants one of each even where a single row (n = 1) has none.
        below, above = (h[2:n + 1], h[:n - 1]) if n > 1 else (h[:1], h[:1])
        return dgtsv(below, 2.0 * (h[:n] + h[1:n + 1]), above, b)[3]

    if durations.shape[1] == 1 or (durations == durations[:, :1]).all():
        return solve(durations[:, 0], rhs)
    return np.stack([solve(durations[:, j], rhs[:, j]) for j in range(positions.shape[1])], axis=1)


def cubic_durations_from_state(distance, speed, v_max, a_max):
    """The durations T (s) in which the cubic from speed u (J,) rad/s toward a target d > 0 (J,)
    rad away (u >= 0) to rest there is monotone and keeps |v| <= v_max, |a| <= a_max: the
    interval [lower, upper] (J,) each, empty (lower > upper) where there is none.

    In x = t/T (the Hermite cubic, v1 = 0) the velocity is (1 - x)(u + c x) with c = 6d/T - 3u,
    the acceleration (6d - 4uT)/T^2 at the start and -(6d - 2uT)/T^2 at the end (linear between):
    * monotone iff u + c >= 0 at x -> 1: T <= 3d/u;
    * velocity: its peak (c + u)^2 / 4c (for c > u; else u) grows with c, so |v| <= v_max iff
      c <= 2 v_max - u + 2 sqrt(v_max (v_max - u)): T >= 3d / (v_max + u + sqrt(v_max (v_max - u)));
    * the end's braking: a_max T^2 + 2uT - 6d >= 0, T >= 6d / (u + sqrt(u^2 + 6 a_max d)) (this
      bounds the start's speed-up 6d - 4uT <= a_max T^2 too);
    * the start's braking 4uT - 6d <= a_max T^2, where u^2 >= 1.5 a_max d, holds below the
      smaller root, T <= 6d / (2u + sqrt(4u^2 - 6 a_max d)) (the larger one is beyond 3d/u).
    At u = 0 the lower end is the rest-to-rest max(1.5 d/v_max, sqrt(6 d/a_max)); at
    u^2 = 2 a_max d both ends meet at 2d/u (constant deceleration), and beyond there is none.
    """
    d, u, v, a = distance, speed, v_max, a_max
    with np.errstate(invalid="ignore", divide="ignore"):  # u = 0: no upper end (inf)
        lower = np.maximum(3.0 * d / (v + u + np.sqrt(v * (v - u))),
                           6.0 * d / (u + np.sqrt(u * u + 6.0 * a * d)))
        braking = 4.0 * u * u - 6.0 * a * d
        upper = np.where(braking > 0, 6.0 * d / (2.0 * u + np.sqrt(braking)), 3.0 * d / u)
    return lower, upper


def quintic_fits_from_state(distance, speed, acceleration, v_max, a_max, duration):
    """Whether the quintic from (speed u, acceleration w) toward a target d > 0 away (u >= 0) to
    rest there (velocity and acceleration 0) in `duration` T is monotone and keeps |v| <= v_max,
    |a| <= a_max: booleans, all arguments broadcast together. Exact, in closed form.

    In x = t/T, with U = uT, W = wT^2, the unit form's velocity P'(x) (`hermite_segments`) has
    the double root x = 1 of the rest end: P'(x) = (1 - x)^2 r(x), with
      r(x) = U + (2U + W) x + (30d - 15U - 2.5W) x^2,
    so it is monotone iff r >= 0 on [0, 1] (its ends and its vertex). P''(x) = (1 - x) s(x) with
    s = (1 - x) r' - 2r, and P'''(x) = (1 - x) s' - s: the peaks of |P'| / T and |P''| / T^2 are
    at x = 0 (u and w), x = 1 (0) and the roots of the quadratics s and P''' inside (0, 1).
    (With w = 0 it is monotone iff T <= 2.5 d/u: r(1) = 30d - 12U - 1.5W >= 0.)
    """
    T = duration
    U, W = speed * T, acceleration * (T * T)
    r = (U, 2.0 * U + W, 30.0 * distance - 15.0 * U - 2.5 * W)
    s = (W, 2.0 * r[2] - 3.0 * r[1], -4.0 * r[2])
    jerk = (s[1] - s[0], 2.0 * (s[2] - s[1]), -3.0 * s[2])  # P''' in powers of x
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        vertex = -0.5 * r[1] / r[2]
        dip = (r[2] > 0) & (vertex > 0) & (vertex < 1)
        fits = (U >= 0) & (r[0] + r[1] + r[2] >= 0) & (
            ~dip | (r[0] - 0.25 * r[1] * r[1] / r[2] >= 0))
        speed_peak, acceleration_peak = np.abs(U), np.abs(W)
        for x in _unit_quadratic_roots(*s):
            speed_peak = np.fmax(speed_peak, np.abs((1 - x) ** 2 * _quadratic(r, x)))
        for x in _unit_quadratic_roots(*jerk):
            acceleration_peak = np.fmax(acceleration_peak, np.abs((1 - x) * _quadratic(s, x)))
        return fits & (speed_peak <= v_max * T) & (acceleration_peak <= a_max * (T * T)) & (
            np.abs(r[2]) + np.abs(s[1]) < np.inf)  # nothing overflowed


def _quadratic(c, x):
    """c[0] + c[1] x + c[2] x^2."""
    return c[0] + x * (c[1] + x * c[2])


def _unit_quadratic_roots(c0, c1, c2):
    """The real roots of c0 + c1 x + c2 x^2 (arrays) inside (0, 1), NaN where there is none:
    two arrays, by the cancellation-free q = -(c1 + sgn(c1) sqrt(c1^2 - 4 c2 c0)) / 2, x = q / c2
    and c0 / q (c2 = 0: the linear root -c0 / c1 alone)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        q = -0.5 * (c1 + np.copysign(np.sqrt(c1 * c1 - 4.0 * c2 * c0), c1))
        roots = (q / c2, c0 / q)
    return tuple(np.where((x > 0) & (x < 1), x, np.nan) for x in roots)


def first_fitting(fits, lower, upper, points=256, refine=64, tolerance=1e-9):
    """The smallest duration T in [lower, upper] (arrays of one shape, 0 < lower <= upper < inf)
    with fits(T) true, to a relative `tolerance` (fits holds at the T returned), and whether
    there is one: (T, found), arrays of that shape.

    fits takes durations (K, ...) and answers for each. A geometric grid of `points` over
    [lower, upper] finds the first that fits; then `refine` points between it and the one
    before, again and again, narrow that down. A set that fits narrower than the grid's step (a
    relative (upper / lower)^(1 / (points - 1)) - 1) can be missed: the answer is then a later
    one, or none.
    """
    def first_of(grid, lo):
        """The first of each column of grid (K, ...) that fits, and the one before it (lo where
        the first fits)."""
        ok = fits(grid)
        first = ok.argmax(axis=0)[None]
        before = np.take_along_axis(grid, np.maximum(first - 1, 0), axis=0)[0]
        return (ok.any(axis=0), np.take_along_axis(grid, first, axis=0)[0],
                np.where(first[0] > 0, before, lo))

    shape = (-1,) + (1,) * np.ndim(lower)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        grid = lower * (upper / lower) ** np.linspace(0.0, 1.0, points).reshape(shape)
    grid[0], grid[-1] = lower, upper
    found, hi, lo = first_of(grid, lower)
    steps = np.linspace(0.0, 1.0, refine + 1)[1:].reshape(shape)
    while np.any(found & (hi - lo > tolerance * hi)):
        sub = lo + (hi - lo) * steps
        sub[-1] = hi  # fits: the first that fits is there or before
        _, hi, lo = first_of(sub, lo)
    return hi, found


def derivative(coeffs):
    """Ascending coefficients (..., D+1) -> those of the derivative (..., D)."""
    return coeffs[..., 1:] * np.arange(1, coeffs.shape[-1])


def peak_abs(coeffs, h):
    """Exact max |p(t)| on [0, h] of a few polynomials of degree <= 4, ascending coefficients
    (..., D+1), h broadcastable to (...): (...), one polynomial at a time in floats.

    The peak is at an end or where p' = 0 inside, found in x = t/h on [0, 1] (coefficients
    c_k h^k) by `_peak_on_unit_interval`, the exact solver behind every peak. The planner does
    not call this: `derivative_bounds` and `largest_peaks` pick the few segments that need that
    solver. It is the tests' reference, a segment at a time.
    """
    shape = coeffs.shape[:-1]
    if coeffs.shape[-1] == 0:  # the derivative of a constant
        return np.zeros(shape)
    b = _unit_interval(coeffs, h)
    return np.array([_peak_on_unit_interval(row) for row in b.T.tolist()]).reshape(shape)


def lowest_on_interval(coeffs, h):
    """Exact min p(t) on [0, h] of one polynomial, ascending coefficients (D+1,) in t, D <= 4:
    at t = 0, t = h, or a real root of p' inside (in x = t/h, as `_peak_on_unit_interval`)."""
    b = (np.asarray(coeffs, dtype=float) * float(h) ** np.arange(len(coeffs))).tolist()
    return min([b[0], sum(b)] + _critical_values(b))


_TURNS = tuple(k * 2.0 * math.pi / 3.0 for k in range(3))  # the trigonometric form's angles


def _peak_on_unit_interval(b):
    """max |p(x)| on [0, 1] of p(x) = sum_k b[k] x^k (a list): at x = 0, x = 1, or a real root
    of p' inside (`_real_roots`)."""
    peak = max(abs(b[0]), abs(sum(b)))
    for value in _critical_values(b):
        if abs(value) > peak:
            peak = abs(value)
    return peak


def _critical_values(b):
    """p(x) = sum_k b[k] x^k (a list) at the real roots of p' inside (0, 1), a list."""
    values = []
    for x in _real_roots([k * b[k] for k in range(1, len(b))]):
        if 0.0 < x < 1.0:
            value = 0.0
            for coefficient in reversed(b):
                value = value * x + coefficient
            values.append(value)
    return values


def _real_roots(c):
    """Real roots of sum_k c[k] x^k (a list, degree <= 3), in closed form; of a cubic whose
    cubic term is under _NEARLY_QUADRATIC of its largest, those inside (0, 1) (all the callers
    use), by `_roots_between_turns`.

    Leading terms below 1e-12 of the largest are dropped: for p' = c on [0, 1] they move p by
    less than that (and its value at an extremum only to second order). A quadratic by the
    cancellation-free q = -(c1 + sgn(c1) sqrt(c1^2 - 4 c2 c0))/2, x = q/c2 and c0/q. A cubic
    depressed to y^3 + p y + r (x = y - b/3): three real roots by the trigonometric form where
    r^2/4 + p^3/27 < 0, else the one by Cardano's formula with real cube roots; a Newton step
    polishes them. Nearly quadratic, the shift b/3 is large and y^3 + p y + r cancels it away
    (a quintic segment whose knot accelerations act over 1e11 s: no root near the right one).
    """
    largest = max(map(abs, c), default=0.0)
    while c and abs(c[-1]) <= 1e-12 * largest:
        c = c[:-1]
    if len(c) < 2:
        return ()
    if len(c) == 2:
        return (-c[0] / c[1],)
    if len(c) == 3:
        c0, c1, c2 = c
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc < 0.0:
            return ()
        q = -0.5 * (c1 + math.copysign(math.sqrt(disc), c1))
        return (q / c2, c0 / q) if q != 0.0 else (0.0,)
    if abs(c[3]) < _NEARLY_QUADRATIC * largest:
        return _roots_between_turns(c)
    c0, c1, c2, c3 = c
    b, c1, d = c2 / c3, c1 / c3, c0 / c3
    p = c1 - b * b / 3.0
    r = 2.0 * b * b * b / 27.0 - b * c1 / 3.0 + d
    disc = r * r / 4.0 + p * p * p / 27.0
    shift = b / 3.0
    if disc < 0.0:
        m = 2.0 * math.sqrt(-p / 3.0)
        angle = math.acos(max(-1.0, min(1.0, 3.0 * r / (p * m)))) / 3.0
        roots = [m * math.cos(angle - turn) - shift for turn in _TURNS]
    else:
        root = math.sqrt(disc)
        roots = [math.cbrt(-r / 2.0 + root) + math.cbrt(-r / 2.0 - root) - shift]
    polished = []
    for x in roots:
        slope = (3.0 * x + 2.0 * b) * x + c1
        if slope != 0.0:
            step = (((x + b) * x + c1) * x + d) / slope
            if math.isfinite(step):
                x -= step
        polished.append(x)
    return polished


_NEARLY_QUADRATIC = 1e-3
"""A cubic whose cubic term is below this fraction of its largest has its roots in (0, 1)
found by `_roots_between_turns`: Cardano's shift, larger than 300, would cost their digits."""


def _roots_between_turns(c):
    """The roots inside (0, 1) of the cubic sum_k c[k] x^k (a list) where it changes sign: its
    turning points (the roots of its derivative, a quadratic in closed form) split [0, 1] into
    monotone pieces, each with at most one root, found by bisection to the last bit. A root
    without a sign change is a double one: where p' = c only touches 0, p has no extremum."""
    def value(x):
        return ((c[3] * x + c[2]) * x + c[1]) * x + c[0]

    turns = [x for x in _real_roots([c[1], 2.0 * c[2], 3.0 * c[3]]) if 0.0 < x < 1.0]
    edges = [0.0] + sorted(turns) + [1.0]
    roots = []
    for lo, hi in zip(edges, edges[1:]):
        start, end = value(lo), value(hi)
        rising = end > start
        if (start > 0.0) == rising or (end < 0.0) == rising:
            continue  # no sign change on this monotone piece
        mid = 0.5 * (lo + hi)
        while lo < mid < hi:
            lo, hi = (mid, hi) if (value(mid) < 0.0) == rising else (lo, mid)
            mid = 0.5 * (lo + hi)
        roots.append(mid)
    return roots


def _unit_interval(coeffs, h):
    """Planes (D+1, S) of c_k h^k: the polynomials (..., D+1) on [0, h] in x = t/h on [0, 1].
    Segments beyond LONG seconds: c_k times h, k times (h^k alone may overflow)."""
    shape, d1 = coeffs.shape[:-1], coeffs.shape[-1]
    full = np.empty(shape)
    full[...] = h  # broadcast, by a copy (np.broadcast_to's Python wrapper costs more)
    h = full.reshape(-1)
    if h.size and h.max() > LONG:
        b = coeffs.reshape(-1, d1).T.copy()
        for k in range(1, d1):
            b[k:] *= h
        return b
    b = np.empty((d1, len(h)))  # h^k, by repeated products, then times c_k
    b[0] = 1.0
    for k in range(1, d1):
        np.multiply(b[k - 1], h, out=b[k])
    return np.multiply(coeffs.reshape(-1, d1).T, b, out=b)


HULL_PIECES = 4
"""`peak_bounds` bounds each segment by the Bernstein coefficients of this many equal pieces."""


@lru_cache(maxsize=None)
def _hull_matrix(d):
    """(D+1, P D + 1): ascending coefficients a_k of p(x) on [0, 1] @ it = the Bernstein
    coefficients of p on each of P = HULL_PIECES equal pieces [u, u + w], whose convex hull holds p
    there: max |p| <= max |b|. The first P + 1 columns are the values of p at the pieces' ends,
    x = 0, w, ..., 1 (each piece's first and last coefficients); the others its inner ones.

    On a piece, p(u + w y) = sum_k a'_k y^k with a'_k = sum_{m >= k} C(m, k) u^(m-k) w^k a_m, and
    its Bernstein coefficients are b_i = sum_{k <= i} C(i, k) / C(D, k) a'_k.
    """
    k, i = np.arange(d + 1)[:, None], np.arange(d + 1)
    bernstein = np.where(k <= i, comb(i, k) / comb(d, k), 0.0)
    w = 1.0 / HULL_PIECES
    pieces = np.stack([
        np.where(k >= i, comb(k, i) * (piece * w) ** np.maximum(k - i, 0) * w ** i, 0.0) @ bernstein
        for piece in range(HULL_PIECES)], axis=1)  # (D+1, P, D+1)
    # A piece's last coefficient is the next one's first: p at the P + 1 ends, then the rest.
    return np.concatenate([pieces[:, :, 0], pieces[:, -1:, d],
                           pieces[:, :, 1:d].reshape(d + 1, -1)], axis=1)


class PeakBounds(NamedTuple):
    """Bounds on the exact peak |p| of each segment (...): upper and lower (the same array where
    they are exact; None where not asked for), and solve(i), the exact peak of segment i (an
    index into the flat (...))."""

    upper: np.ndarray
    lower: np.ndarray
    solve: object


def peak_bounds(coeffs, h):
    """Bounds on `peak_abs` of each segment, without solving: a PeakBounds.

    upper: the largest |Bernstein coefficient| on HULL_PIECES pieces of [0, h] (the convex hull
    holds p); lower: the largest |p| at the pieces' ends. Where they are equal the bound is the
    exact peak. Degree <= 2: the ends and the vertex x = -c_1 / (2 c_2) (in x = t/h) give the
    exact peak, returned as both. coeffs (..., D+1), h broadcastable to (...).
    """
    shape = coeffs.shape[:-1]
    if coeffs.shape[-1] == 0:  # the derivative of a constant
        return _unit_peak_bounds(np.zeros((0, math.prod(shape))), shape)
    return _unit_peak_bounds(_unit_interval(coeffs, h), shape)


def _unit_peak_bounds(b, shape):
    """`peak_bounds` of polynomials on [0, 1] given as planes (D+1, S), shaped (...) of size S."""
    d = len(b) - 1
    if d < 0:  # the derivative of a constant: 0
        zero = np.zeros(shape)
        return PeakBounds(zero, zero, lambda i: 0.0)
    if d < 3:
        peak = np.maximum(np.abs(b[0]), np.abs(b.sum(axis=0)))
        if d == 2:
            with np.errstate(invalid="ignore", divide="ignore"):
                x = np.fmin(np.fmax(-0.5 * b[1] / b[2], 0.0), 1.0)  # fmax: NaN -> 0
            np.maximum(peak, np.abs((b[2] * x + b[1]) * x + b[0]), out=peak)
        peak = peak.reshape(shape)
        return PeakBounds(peak, peak, peak.ravel().__getitem__)
    hull = np.abs(_hull_matrix(d).T @ b)  # (pieces (D+1), segments), the pieces' ends first
    return PeakBounds(hull.max(axis=0).reshape(shape),
                      hull[:HULL_PIECES + 1].max(axis=0).reshape(shape),
                      lambda i: _peak_on_unit_interval(b[:, i].tolist()))


def derivative_bounds(unit, h, lower=True):
    """`peak_bounds` of the velocity and of the acceleration of segments in unit form (planes
    (D+1, M, J), lasting h (M, J or 1) seconds), from the unit form itself: in x = t/h the
    velocity is P'(x) / h with P'(x) = sum_k k b_k x^(k-1), the acceleration P''(x) / h^2.

    Up to cubic segments both are exact: velocity at the ends and the vertex, acceleration at
    the ends (cubics: the four end values in one product). Higher degrees are bounded by the
    Bernstein coefficients of P' and P'' on HULL_PIECES pieces, all in one product
    (`_derivative_hull_matrix`); lower=False leaves their lower bounds out (None).
    """
    d1, shape = len(unit), unit.shape[1:]
    b = unit.reshape(d1, -1)
    inverse = 1.0 / h
    if inverse.shape != shape:  # broadcast once, by a copy
        full = np.empty(shape)
        full[...] = inverse
        inverse = full
    inverse = inverse.reshape(-1)
    if d1 == 4:  # P' at its ends and its vertex, P'' at its ends: exact, in few passes
        ends = _CUBIC_ENDS @ b[1:]  # P'(0), P'(1), P''(0), P''(1)
        v0, _, a0, a1 = ends
        slope_change = a0 - a1  # -P''' (a constant)
        with np.errstate(invalid="ignore", divide="ignore"):
            x = np.fmin(np.fmax(a0 / slope_change, 0.0), 1.0)  # P''(x) = 0; fmax: NaN -> 0
        vertex = np.abs(v0 + x * (a0 - 0.5 * x * slope_change))  # P'(x), Taylor from x = 0
        np.abs(ends, out=ends)
        velocity = np.maximum(ends[0], ends[1])
        np.maximum(velocity, vertex, out=velocity)
        velocity *= inverse
        acceleration = np.maximum(ends[2], ends[3])
        acceleration *= inverse * inverse
        velocity, acceleration = velocity.reshape(shape), acceleration.reshape(shape)
        return (PeakBounds(velocity, velocity, velocity.ravel().__getitem__),
                PeakBounds(acceleration, acceleration, acceleration.ravel().__getitem__))
    if d1 < 4:
        velocity = b[1:] * (np.arange(1.0, d1)[:, None] * inverse)
        acceleration = velocity[1:] * (np.arange(1.0, d1 - 1)[:, None] * inverse)
        return _unit_peak_bounds(velocity, shape), _unit_peak_bounds(acceleration, shape)
    matrix, (ends_v, rows_v, ends_a, rows_a) = _derivative_hull_matrix(d1)
    hull = np.abs(matrix @ b[1:])  # b_0 does not move P' or P''
    upper_v, upper_a = hull[:rows_v].max(axis=0), hull[rows_v:].max(axis=0)
    upper_v *= inverse
    inverse_squared = inverse * inverse
    upper_a *= inverse_squared
    lower_v = lower_a = None
    if lower:
        lower_v = (hull[:ends_v].max(axis=0) * inverse).reshape(shape)
        lower_a = (hull[rows_v:ends_a].max(axis=0) * inverse_squared).reshape(shape)

    def solver(order):
        factors = _derivative_factors(d1, order)

        def solve(i):
            """max |P'| / h (order 1) or |P''| / h^2 (order 2) of segment i, exactly."""
            derivative = [f * c for f, c in zip(factors, b[order:, i].tolist())]
            return _peak_on_unit_interval(derivative) * float(inverse[i]) ** order
        return solve

    return (PeakBounds(upper_v.reshape(shape), lower_v, solver(1)),
            PeakBounds(upper_a.reshape(shape), lower_a, solver(2)))


_CUBIC_ENDS = np.array([[1.0, 0.0, 0.0],   # unit-form b_1..b_3 @ it: P'(0) = b_1,
                        [1.0, 2.0, 3.0],   # P'(1) = b_1 + 2 b_2 + 3 b_3,
                        [0.0, 2.0, 0.0],   # P''(0) = 2 b_2,
                        [0.0, 2.0, 6.0]])  # P''(1) = 2 b_2 + 6 b_3


@lru_cache(maxsize=None)
def _derivative_factors(d1, order):
    """k! / (k - order)! of b_k, k = order..D, in P^(order)(x) = sum_k k! / (k - order)! b_k
    x^(k - order)."""
    return tuple(math.perm(k, order) for k in range(order, d1))


@lru_cache(maxsize=None)
def _derivative_hull_matrix(d1):
    """Unit-form planes b (D+1, S) @ the matrix (rows, D+1) = the Bernstein coefficients of
    P'(x) on HULL_PIECES pieces (its values at the pieces' ends first), then those of P''(x)
    (likewise), from b_1..b_D (the matrix's columns); with the row counts (P' ends, P', then
    P'' ends, P' and P'') that end each group."""
    rows, ends = [], []
    for order in (1, 2):
        derivative = np.zeros((d1 - order, d1))  # P^(order) from b_0..b_D
        derivative[:, order:] = np.diag(_derivative_factors(d1, order))
        start = sum(len(r) for r in rows)
        rows.append(_hull_matrix(d1 - 1 - order).T @ derivative)
        ends += [start + HULL_PIECES + 1, start + len(rows[-1])]
    return np.concatenate(rows)[:, 1:], tuple(ends)


def value_bounds(coeffs, h):
    """Bounds lower <= p(t) <= upper on [0, h] of each segment (...), from the Bernstein
    coefficients of HULL_PIECES pieces (their convex hull holds p), without solving.
    coeffs (..., D+1), h broadcastable to (...)."""
    shape, d = coeffs.shape[:-1], coeffs.shape[-1] - 1
    hull = _hull_matrix(d).T @ _unit_interval(coeffs, h)
    return hull.min(axis=0).reshape(shape), hull.max(axis=0).reshape(shape)


def largest_peaks(bounds, floor):
    """Per joint, the largest exact |p| over its segments where it reaches floor (J,), and the
    first segment that holds it: values (J,) and segments (J,). Below floor: a lower bound.

    bounds: PeakBounds of segments (M, J), with lower bounds (`peak_bounds`, `derivative_bounds`).
    Only a segment whose upper bound reaches both floor and the largest |p| known for its joint
    (the lower bounds, then the peaks solved so far), less a relative 1e-12 for rounding, can
    hold the maximum; those are solved (`PeakBounds.solve`) in order of their upper bound,
    largest first, and update their joint's largest and first segment in place of an (M, J) copy
    of the lower bounds.
    """
    upper, lower, solve = bounds
    largest, first = lower.max(axis=0), lower.argmax(axis=0)
    best = np.fmax(largest, floor) * (1.0 - 1e-12)
    index = np.flatnonzero((upper >= best) & (upper > lower))  # segment * J + joint
    if len(index):
        index = index[np.argsort(-upper.ravel()[index], kind="stable")]
        largest, first, best = largest.tolist(), first.tolist(), best.tolist()
        for i, u, low in zip(index.tolist(), upper.ravel()[index].tolist(),
                             lower.ravel()[index].tolist()):
            s, k = divmod(i, upper.shape[1])
            if u >= best[k]:  # NaN floors (0 peaks over infinite limits) solve nothing
                exact = max(low, solve(i))
                if exact > largest[k] or (exact == largest[k] and s < first[k]):
                    largest[k], first[k] = exact, s
                best[k] = max(best[k], exact * (1.0 - 1e-12))
        largest, first = np.array(largest), np.array(first)
    return largest, first


@lru_cache(maxsize=None)
def _derivative_matrix(d1):
    """(D+1, 3 (D+1)): ascending coefficients a_i of p @ it = columns (r, k) of the coefficient
    of dt^k in the r-th derivative of p, (k + r)! / k! a_(k+r) (0 past the degree)."""
    matrix = np.zeros((d1, 3, d1))
    for k in range(d1):
        for r in range(min(3, d1 - k)):
            matrix[k + r, r, k] = math.perm(k + r, r)
    return matrix.reshape(d1, 3 * d1)


def _runs(groups, t, tc):
    """For times t sorted (K >= 64) with runs of 16 or more in a segment on average: per group of
    breaks (G, M+1), the start and the length of each segment's run in tc (t clipped to the
    breaks), the last segment's from its start on. Else None."""
    if len(t) < 64 or not np.all(t[1:] >= t[:-1]):  # NaN is not sorted either
        return None
    starts = [np.searchsorted(tc, b[:-1]) for b in groups]
    counts = [np.diff(lo, append=len(t)) for lo in starts]
    if sum(map(np.count_nonzero, counts)) * 16 > len(t) * len(groups):
        return None
    return list(zip(starts, counts))


def _horner(coefficients, x):
    """sum_k c[..., k] x^k, coefficients (..., D+1) and x broadcast to (...): by Horner's rule,
    finite wherever the terms are."""
    value = coefficients[..., -1]
    for k in range(coefficients.shape[-1] - 2, -1, -1):
        value = value * x + coefficients[..., k]
    return value


def _powers(powers):
    """powers (D+1, ...) with dt in row 1 -> 1, dt, dt^2, ..., dt^D down the rows, by repeated
    products."""
    powers[0] = 1.0
    for k in range(2, len(powers)):
        np.multiply(powers[k - 1], powers[1], out=powers[k])
    return powers


class PiecewisePolynomial:
    """All joints of a trajectory, sampled for position, velocity and acceleration together.

    breaks (M+1,) seconds from 0, shared by all joints, or (J, M+1), each joint's own (kept as
    one row when all rows are equal); position (M, J, D+1) ascending coefficients per segment
    and joint, D >= 1; final_positions (J,) the positions held exactly after a joint's last break.
    At the last break itself: the end state as planned, final_positions, end_velocities and
    end_accelerations (J,) where the plan sets them (a knot's given or rest values), else the last
    piece's end value (the lecture's cubic 15 -> 75 deg in 3 s: -40 deg/s^2).
    Velocity and acceleration coefficients are derived once, in one matrix product for all
    segments, and packed so that one more per segment evaluates all three for every joint:
    packed[m] @ [1, dt, ..., dt^D] gives p, v, a of joint 0, then of joint 1, ...
    """

    def __init__(self, breaks, position, final_positions, end_velocities=None,
                 end_accelerations=None):
        m, j, d1 = position.shape
        breaks = np.asarray(breaks, dtype=float)
        if breaks.ndim == 2 and (breaks == breaks[:1]).all():
            breaks = breaks[0]
        self.breaks = breaks
        self.position = position
        # (M, 3J, D+1): rows p, v, a of each joint; the powers of dt across.
        self._packed = (position.reshape(m * j, d1) @ _derivative_matrix(d1)).reshape(m, 3 * j, d1)
        hold = np.zeros((j, 3))
        hold[:, 0] = self.final_positions = final_positions
        self._hold = hold.ravel()
        self._planned_end = end_velocities, end_accelerations

    @cached_property
    def _end(self):
        """(3J,) like _hold: the state at each joint's last break (see the class docstring)."""
        groups = np.atleast_2d(self.breaks)
        m, _, d1 = self._packed.shape
        last = self._packed[-1].reshape(len(groups), -1, d1)  # (G, 3J/G, D+1)
        powers = np.empty((d1, len(groups)))
        np.subtract(groups[:, -1], groups[:, -2], out=powers[1])
        if self._long:  # Horner's rule: dt^k may overflow
            end = _horner(last, powers[1][:, None]).reshape(-1, 3)
        else:
            end = np.einsum("grd,dg->gr", last, _powers(powers)).reshape(-1, 3)
        end[:, 0] = self.final_positions
        for column, values in enumerate(self._planned_end, start=1):
            if values is not None:
                end[:, column] = values
        return end.ravel()

    @cached_property
    def _long(self):
        """Whether a break lies beyond LONG: then samples are Horner's."""
        return bool(self.breaks[..., -1].max() > LONG)

    @cached_property
    def _durations(self):
        """Seconds each segment lasts, (M, 1) when the joints share breaks, else (M, J)."""
        return np.diff(np.atleast_2d(self.breaks), axis=1).T

    @cached_property
    def _group_time_breaks(self):
        """The breaks of every group in one sorted array, for one search: g + 1j t of break t
        of group g, as complex numbers sort by real part, then imaginary part."""
        groups = np.atleast_2d(self.breaks)
        return (np.arange(len(groups))[:, None] + 1j * groups).ravel()

    def peaks(self):
        """The exact largest |velocity| and |acceleration| of each joint, (J,) each."""
        h = self._durations
        velocity = derivative(self.position)
        return tuple(largest_peaks(peak_bounds(c, h), 0.0)[0]
                     for c in (velocity, derivative(velocity)))

    def position_bounds(self):
        """Bounds (J,) each below the lowest and above the highest position of each joint, at
        any time (`value_bounds` of every segment, and the final positions)."""
        lower, upper = value_bounds(self.position, self._durations)
        return (np.minimum(lower.min(axis=0), self.final_positions),
                np.maximum(upper.max(axis=0), self.final_positions))

    def sample(self, t):
        """(K,) seconds -> (K, 3, J): positions, velocities and accelerations.

        The joints go in G groups that share breaks: all of them, or each on its own. Sorted
        times with long runs in each segment take one small matrix product per run and group,
        others one product per sample (breaks beyond LONG: Horner's rule per sample).
        """
        groups = np.atleast_2d(self.breaks)  # (G, M+1)
        m, _, d1 = self._packed.shape
        packed = self._packed.reshape(m, len(groups), -1, d1)  # (M, G, 3J/G, D+1)
        hold = self._hold.reshape(len(groups), -1, 1)
        tc = np.clip(t, 0.0, groups[:, -1].max())
        runs = None if self._long else _runs(groups, t, tc)
        if runs is not None:
            out = np.empty((len(groups), packed.shape[2], len(t)))
            powers = np.empty((d1, len(t)))
            for g, (b, (lo, counts)) in enumerate(zip(groups, runs)):
                np.subtract(tc, np.repeat(b[:-1], counts), out=powers[1])
                _powers(powers)
                for segment, (start, count) in enumerate(zip(lo.tolist(), counts.tolist())):
                    if count:
                        run = slice(start, start + count)
                        np.matmul(packed[segment, g], powers[:, run], out=out[g, :, run])
                end = np.searchsorted(t, b[-1]), np.searchsorted(t, b[-1], side="right")
                out[g, :, end[0]:end[1]] = self._end.reshape(hold.shape)[g]
                out[g, :, end[1]:] = hold[g]
        else:
            rows = np.arange(len(groups))[:, None]
            index = np.searchsorted(self._group_time_breaks, rows + 1j * tc, side="right")
            index = np.minimum(index - rows * groups.shape[1] - 1, m - 1)  # in its group
            powers = np.empty((d1,) + index.shape)  # (D+1, G, K)
            np.subtract(tc, groups[rows, index], out=powers[1])
            if self._long:  # Horner's rule: dt^k may overflow
                with np.errstate(over="ignore", invalid="ignore"):  # past a group's end: held
                    out = _horner(packed[index, rows], powers[1][..., None]).transpose(0, 2, 1)
            else:
                out = np.einsum("dgk,gkrd->grk", _powers(powers), packed[index, rows])
            np.copyto(out, hold, where=(t > groups[:, -1:])[:, None])
            at_end = t == groups[:, -1:]
            if at_end.any():
                np.copyto(out, self._end.reshape(hold.shape), where=at_end[:, None])
        return out.reshape(-1, 3, len(t)).transpose(2, 1, 0)
