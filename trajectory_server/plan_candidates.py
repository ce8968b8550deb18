"""The candidates of `interpolation.plan`'s fit (step 2, `plan_fit`): for one set of segment
durations, the trajectory a method makes, how far its peaks are from the limits, and, once it
is chosen, its PiecewisePolynomial (as ruckig's Profile holds one fitted profile). Radians and
seconds; numpy and scipy only.

A builder per family makes a candidate from durations (N-1, J) and the stretch (J,) they carry:
`PolynomialBuilder` (linear, cubic, spline, quintic: one polynomial per segment) and
`LSPBBuilder` (linear segments with parabolic blends, optionally through pseudo via points).
Their candidates answer the same questions: `limit_ratio` (the stretch that would bring the peaks
to the limits), `worst` (the peak to name in a rejection) and `polynomial`; a polynomial
candidate also stretches exactly (`stretched`: its peaks scale as 1/k and 1/k^2), an LSPB one
says how its blends fit (`blend_stretch`, `raise_if_infeasible`). `kind` tells them apart.
"""

import math

import numpy as np

from . import lspb
from .limits import LIMIT_TOLERANCE
from .plan_durations import REST_TO_REST_PEAKS
from .polynomial import (PiecewisePolynomial, derivative_bounds, heuristic_via_velocities,
                         hermite_segments, largest_peaks, spline_via_velocities,
                         time_coefficients)

DEFAULT_BLEND_FACTOR = 1.5
"""LSPB with neither blend_acceleration nor max_acceleration: each joint blends at this multiple
of the smallest acceleration with which its blends fit the given times."""


class PolynomialBuilder:
    """linear, cubic, spline and quintic: one polynomial per segment, from a PlanInput."""

    def __init__(self, plan_input):
        p = plan_input
        self.method, self.q, self.v_knots, self.a_knots = p.method, p.q, p.v_knots, p.a_knots
        self.via_velocities = p.via_velocities
        # None from rest; else they replace the first knot's values where they are not 0
        self.v_start = p.v_start if p.moving else None
        self.a_start = p.a_start if p.accelerating else None
        # Times from the limits: the rest-to-rest segments that set them reach their limits
        # exactly, a tie that `_peak_ratio` would solve segment by segment.
        self.rest_to_rest_ties = p.steps is None
        # Synchronized: every joint passes each knot at the same time (one row of breaks).
        self.shared_times = p.synchronize

    def build(self, h, scale):
        """The candidate for segment durations h (N-1, J or 1) s, a stretch `scale` (J,) of the
        given times (given knot velocities become v / scale, accelerations a / scale^2)."""
        q, method, known = self.q, self.method, None
        v = a = None
        if method == "linear":
            unit = np.stack([q[:-1], q[1:] - q[:-1]])
        else:
            v = self._knot_velocities(h, scale)
            if method == "quintic":  # a None: all 0
                if self.a_knots is not None or self.a_start is not None:
                    a = np.zeros(q.shape) if self.a_knots is None else \
                        self.a_knots / (scale * scale)
                    if self.a_start is not None:
                        a[0] = np.where(self.a_start != 0, self.a_start, a[0])
                if self.rest_to_rest_ties:
                    known = _rest_to_rest_peaks(q, v, a, h)
            unit = hermite_segments(5 if method == "quintic" else 3, q, v, h, a)
        return PolynomialCandidate(self, unit, h, knot_times(h), v, a, known)

    def _knot_velocities(self, h, scale):
        q, given = self.q, self.v_knots
        v = np.zeros(q.shape) if given is None else given / scale
        if self.v_start is not None:
            v[0] = np.where(self.v_start != 0, self.v_start, v[0])
        if len(q) > 2:
            if self.method == "spline":
                v[1:-1] = spline_via_velocities(q, h, v[0], v[-1])
            elif given is None and self.via_velocities == "heuristic":
                v[1:-1] = heuristic_via_velocities(q, h)
        return v


class PolynomialCandidate:
    """Segments in unit form (`hermite_segments`) lasting h (N-1, J or 1) s, made from knot
    velocities v and accelerations a (N, J) or None; known: segments whose exact peaks are
    known (`_rest_to_rest_peaks`) or None."""

    kind = "polynomial"
    blend_stretch = None  # no blends to fit

    def __init__(self, builder, unit, h, knot_times, v, a, known=None):
        self._builder, self._unit, self._h, self._v, self._a = builder, unit, h, v, a
        self._known = known
        self.knot_positions, self.knot_times = builder.q, knot_times

    def limit_ratio(self, v_max, a_max, synchronize):
        """Per joint (J,), or alike if synchronize: the stretch of time that would bring the
        exact peaks to the limits (`_peak_ratio`)."""
        bounds = derivative_bounds(self._unit, self._h, lower=False)
        return _peak_ratio(bounds, v_max, a_max, synchronize, self._known)

    def worst(self, which, limit):
        """The largest exact peak of velocity (which 0) or acceleration (1) against limit (J,):
        its segment, joint and value, the first in (segment, joint) order on ties."""
        bounds = derivative_bounds(self._unit, self._h)[which]
        with np.errstate(invalid="ignore"):  # inf * 0 where a limit is infinite: NaN floor
            floor = limit * (bounds.lower / limit).max()
        peak, segment = largest_peaks(bounds, floor)
        return _first_largest(peak / limit, segment, peak)

    def stretched(self, k):
        """The same path in time stretched by k (J,), or by one number k for all joints: the
        unit form is the same in x = t/h (so velocities / k, accelerations / k^2), knot times
        k t."""
        v, a = self._v, self._a
        return PolynomialCandidate(self._builder, self._unit, self._h * k, self.knot_times * k,
                                   None if v is None else v / k,
                                   None if a is None else a / (k * k))

    def polynomial(self):
        """The PiecewisePolynomial of the chosen candidate."""
        builder, v, a = self._builder, self._v, self._a
        coeffs = time_coefficients(self._unit, self._h, None if v is None else v[:-1],
                                   None if a is None else a[:-1])
        breaks = self.knot_times[:, 0] if builder.shared_times else self.knot_times.T
        # The end state as planned: the last knot's velocity, and for quintic acceleration.
        end_acceleration = None if builder.method != "quintic" else \
            np.zeros(builder.q.shape[1]) if a is None else a[-1]
        return PiecewisePolynomial(breaks, coeffs, builder.q[-1], None if v is None else v[-1],
                                   end_acceleration)


class LSPBBuilder:
    """Linear segments with parabolic blends, optionally through pseudo via points, from a
    PlanInput."""

    def __init__(self, plan_input):
        p = plan_input
        self.q, self.blend, self.v_start = p.q, p.blend, p.v_start
        self.pass_through, self.via_velocities = p.pass_through, p.via_velocities
        # Two knots from a moving start, timed from the limits: the trapezoid from v0
        # (`lspb.blends_from_state`), not the lecture's blends through a midpoint knot.
        self.from_state = p.steps is None and len(p.q) == 2 and bool(np.any(p.v_start != 0))

    def build(self, h, scale):
        """The candidate for segment durations h (N-1, J or 1) s (`scale`: unused, the blends
        keep their acceleration)."""
        q, must_contain, v0 = self.q, None, self.v_start
        if self.pass_through and len(q) > 2:
            t = np.concatenate([np.zeros((1, q.shape[1])), np.cumsum(h, axis=0)])
            via = heuristic_via_velocities(q, h) if self.via_velocities == "heuristic" else \
                np.zeros_like(q[1:-1])
            q, t, must_contain = lspb.pseudo_via_points(q, t, via)
            h = np.diff(t, axis=0)
        elif len(q) == 2 and np.any(v0 != 0) and not self.from_state:
            q, h = lspb.midpoint_knots(q, h)
        blend = self.blend
        if not np.isfinite(blend).all():  # neither blend_acceleration nor max_acceleration
            blend = np.where(np.isfinite(blend), blend, [
                DEFAULT_BLEND_FACTOR * lspb.minimum_acceleration(q, h, k, must_contain, v0)
                for k in range(q.shape[1])])
        b = lspb.blends_from_state(q, h, blend, v0) if self.from_state else \
            lspb.blends(q, h, blend, v0)
        return LSPBCandidate(q, h, b, blend, v0, must_contain)


class LSPBCandidate:
    """LSPB blends b (`lspb.Blends`) through knots q (N', J) over durations h (N'-1, J) at blend
    accelerations blend (J,), leaving q[0] at v0 (J,); must_contain: pseudo via points' midpoints
    the blends must leave room for, or None."""

    kind = "lspb"

    def __init__(self, q, h, b, blend, v0, must_contain):
        self._q, self._h, self._b, self._blend, self._v0 = q, h, b, blend, v0
        self._must_contain = must_contain
        self.knot_positions, self.knot_times = q, knot_times(h)
        # No negative linear time (and no midpoint to contain): the blends' share of each
        # segment, t_d - t_lin, is within t_d, so they fit without computing how well.
        fit = must_contain is None and b.linear_times.min() >= 0  # False for NaN
        # (segments, J) stretches the blends need (> 1: misfit), or None: they fit
        self.blend_stretch = None if fit else lspb.stretch_needed(b, h, must_contain)

    def limit_ratio(self, v_max, a_max, synchronize):
        """Per joint (J,), or alike if synchronize: the peak |velocity| of the linear parts over
        v_max (the blends keep their acceleration, checked against a_max up front)."""
        return alike(np.abs(self._b.velocities).max(axis=0) / v_max, synchronize)

    def worst(self, which, limit):
        """Peak |velocity| of each linear part (which 0) or |acceleration| of each blend (1,
        its knot) against limit (J,): segment or knot, joint and value."""
        b = self._b
        peak = np.abs(b.velocities) if which == 0 else \
            np.where(b.blend_times > 0, np.abs(b.accelerations), 0.0)
        excess = peak / limit
        segment = excess.argmax(axis=0)
        joints = np.arange(len(limit))
        return _first_largest(excess[segment, joints], segment, peak[segment, joints])

    def raise_if_infeasible(self):
        """TrajectoryError naming the blend that does not fit (`lspb.raise_if_infeasible`)."""
        lspb.raise_if_infeasible(self._b, self._q, self._h, self._blend, self._must_contain,
                                 self._v0)

    def polynomial(self):
        """The PiecewisePolynomial of the chosen candidate."""
        q = self._q
        return PiecewisePolynomial(*lspb.pieces(self._b, q[0], self._v0), q[-1],
                                   np.zeros(q.shape[1]))


def knot_times(durations):
    """(N, J) times from 0 of the knots that segments of durations (N-1, J) join."""
    times = np.empty((len(durations) + 1, durations.shape[1]))
    times[0] = 0.0
    np.add.accumulate(durations, axis=0, out=times[1:])  # cumsum, without its wrapper
    return times


def alike(ratio, synchronize):
    """Ratios per joint (J,), or if synchronize their largest for every joint."""
    return np.full(len(ratio), ratio.max()) if synchronize else ratio


def _rest_to_rest_peaks(q, v, a, h):
    """The quintic segments (N-1, J) that go from rest to rest (v = a = 0 at both knots; a None:
    all 0), and their exact peaks there: |v| = 15/8 |dq|/h and |a| = 10/sqrt(3) |dq|/h^2."""
    still = v == 0 if a is None else (v == 0) & (a == 0)
    d = np.abs(q[1:] - q[:-1])
    peak_v, peak_a = REST_TO_REST_PEAKS["quintic"]
    return still[:-1] & still[1:], peak_v * d / h, peak_a * d / (h * h)


def _peak_ratio(bounds, v_max, a_max, synchronize, known=None):
    """max(|v| / v_max, sqrt(|a| / a_max)) over the segments (N-1, J) of each joint, or of all
    joints if synchronize, (J,): exact where it exceeds 1 + LIMIT_TOLERANCE; where it does not,
    an upper bound that does not either (the limits hold, by how much does not matter).

    bounds: the PeakBounds of velocity and of acceleration (`derivative_bounds`). Squared, the
    ratio is max((|v| / v_max)^2, |a| / a_max). Where its upper bound exceeds 1 +
    LIMIT_TOLERANCE, the segment with the largest upper bound is solved exactly
    (`PeakBounds.solve`), then those whose upper bound reaches the ratio it gives.
    known: segments (N-1, J) whose exact peaks are known, and their peaks of |v| and |a|
    (`_rest_to_rest_peaks`), or None.
    """
    velocity, acceleration = bounds
    if known is not None:  # bounds that are the peak
        where, *peaks = known
        for quantity_bounds, peak in zip(bounds, peaks):
            np.copyto(quantity_bounds.upper, peak, where=where)
    inverse_v, inverse_a = 1.0 / v_max, 1.0 / a_max  # 0 where unlimited
    upper = velocity.upper * inverse_v  # (N-1, J) squared ratios' upper bounds, in place
    np.multiply(upper, upper, out=upper)
    np.maximum(upper, acceleration.upper * inverse_a, out=upper)
    # The segment with the largest upper bound (of all, or of each joint), flat index segment *
    # J + joint, and that bound (the ratio where it holds).
    joints = upper.shape[1]
    tops = upper.argmax(axis=None if synchronize else 0)
    tops = [int(tops)] if synchronize else (tops * joints + np.arange(joints)).tolist()
    bound = [upper.item(i) for i in tops]
    over = [b > (1 + LIMIT_TOLERANCE) ** 2 for b in bound]
    exact = velocity.upper is velocity.lower and acceleration.upper is acceleration.lower
    if exact or not any(over):
        return np.full(joints, math.sqrt(bound[0])) if synchronize else np.sqrt(bound)
    # Solved, the top segment gives a ratio that the maximum reaches; only segments whose upper
    # bound reaches it too, less a relative 2e-12 for rounding, can hold the maximum, and those
    # are solved as well, the largest bound first.
    limits = [inverse_v.tolist(), inverse_a.tolist()]
    best = [_raise_best(0.0, bounds, limits, i) if o else b for i, o, b in zip(tops, over, bound)]
    reach = [b * (1 - 2e-12) if o else np.inf for o, b in zip(over, best)]
    index = (upper >= (reach[0] if synchronize else np.array(reach))).ravel().nonzero()[0]
    if len(index) > sum(over):  # more than the tops solved
        others = [i for i in index.tolist() if i not in tops]
        for i in sorted(others, key=upper.ravel().__getitem__, reverse=True):
            best[i % len(best)] = _raise_best(best[i % len(best)], bounds, limits, i)
    return np.full(joints, math.sqrt(best[0])) if synchronize else np.sqrt(best)


def _raise_best(best, bounds, inverse_limits, i):
    """The larger of best and the exact squared ratio (`_peak_ratio`) of segment i (an index
    into the flat (N-1, J)): of velocity and of acceleration, the one with the larger upper bound
    first, and the other only if its upper bound can still reach best."""
    joint = i % len(inverse_limits[0])
    (velocity, acceleration), (inverse_v, inverse_a) = bounds, inverse_limits
    ratios = [((velocity.upper.flat[i] * inverse_v[joint]) ** 2, velocity, inverse_v[joint], 2),
              (acceleration.upper.flat[i] * inverse_a[joint], acceleration, inverse_a[joint], 1)]
    if ratios[1][0] > ratios[0][0]:
        ratios.reverse()
    for upper, quantity, inverse, power in ratios:
        if upper < best * (1 - 2e-12):
            break
        exact = quantity.upper is quantity.lower
        peak = quantity.upper.flat[i] if exact else quantity.solve(i)
        best = max(best, _power(peak * inverse, power))
    return best


def _power(x, power):
    """x ** power, inf where it overflows (a Python float raises OverflowError instead: a peak
    of 1e200 times the limit is a ratio beyond any stretch of time)."""
    try:
        return x ** power
    except OverflowError:
        return math.inf


def _first_largest(excess, segment, peak):
    """Of each joint's largest excess (J,) over a limit, in its first segment (J,), the largest,
    the first in (segment, joint) order on ties: segment, joint, peak."""
    joints = np.flatnonzero(excess == excess.max())
    k = int(joints[np.argmin(segment[joints])])
    return int(segment[k]), k, float(peak[k])


