"""Step 2 of `interpolation.plan`: fit the segment durations of step 1 to the limits (as
ruckig's step 2 fits a profile to a given duration). Radians and seconds; numpy and scipy only.

With given times, a trajectory whose exact peaks exceed a limit is rejected (on_limit="reject")
or stretched uniformly by the smallest factor k that fits ("scale"). With times from the limits,
segments that couple (via velocities, the spline, LSPB blends) are stretched the same way. The
polynomial families stretch in one step (their peaks scale exactly as 1/k and 1/k^2); LSPB, and
every family from a moving start (whose state does not scale), iterate to a stretch that fits
and bisect down to the smallest (`LimitFit`).
"""

import numpy as np

from .errors import TrajectoryError
from .limits import LIMIT_TOLERANCE
from .plan_candidates import LSPBBuilder, PolynomialBuilder, alike

_MAX_STRETCH_ITERATIONS = 100
_MAX_TIME_SCALE = 1e3
_BISECTION_TOLERANCE = 1e-10
"""Relative: the bisection stops when the stretch that fits is this close to one that does not."""


class LimitFit:
    """The fit of a PlanInput's segment durations (N-1, J or 1) s to its limits."""

    def __init__(self, plan_input, durations):
        p = self.plan_input = plan_input
        self.durations = durations
        self.builder = LSPBBuilder(p) if p.method == "lspb" else PolynomialBuilder(p)
        # Blends that do not fit raise, unless the times come from the limits or the blends run
        # at max_acceleration and on_limit is "scale".
        self.stretch_blends = p.steps is None or (not p.blend_given and p.on_limit == "scale")

    def solve(self):
        """(the chosen candidate, the stretch (J,) of time it carries, all alike if
        synchronized); TrajectoryError where no stretch fits or on_limit rejects."""
        candidate, scale, misfit = self._stretch()
        if misfit.any():  # >= 0
            scale = self._bisect(scale, misfit)
            candidate, _, _ = self.at(scale)
        return candidate, scale

    def at(self, scale):
        """(candidate, ratio (J,), fits (J,)) for the durations stretched by scale (J,): the
        ratio is the stretch that would bring its peaks to the limits (`_stretch_ratio`)."""
        p = self.plan_input
        candidate = self.builder.build(self.durations * scale, scale)
        ratio = _stretch_ratio(candidate, p.v_max, p.a_max, self.stretch_blends, p.synchronize)
        return candidate, ratio, ratio <= 1 + LIMIT_TOLERANCE  # all alike if synchronize

    def _stretch(self):
        """Stretch until every limit holds: (candidate, scale (J,), misfit (J,), the largest
        scale known not to fit, 0 where none was tried). A polynomial from rest takes the ratio
        as the stretch in one step; otherwise the stretch grows by the ratio (at least 1.25x)
        up to _MAX_TIME_SCALE."""
        p = self.plan_input
        j = p.q.shape[1]
        scale, misfit = np.ones(j), np.zeros(j)
        for _ in range(_MAX_STRETCH_ITERATIONS):
            candidate, ratio, ok = self.at(scale)
            if ok.all():
                return candidate, scale, misfit
            if p.steps is not None and p.on_limit == "reject":
                _raise_limit(candidate, p.v_max, p.a_max)
            if candidate.kind == "polynomial" and not p.pinned:
                # Peaks shrink exactly as 1/k and 1/k^2: the ratio is the stretch.
                scale = ratio if p.synchronize else np.where(ok, 1.0, ratio)  # alike if synced
                # One stretch for all joints as a number: numpy broadcasts (J,) over (N-1, J)
                # slowly.
                return candidate.stretched(scale[0] if p.synchronize else scale), scale, misfit
            misfit = np.where(ok, misfit, scale)
            if misfit.max() >= _MAX_TIME_SCALE:
                _raise_no_stretch(p, candidate, ratio)
            # fmax: a ratio that is NaN (a limit of 1e-300 against a moving start: inf / inf)
            # steps on geometrically too, up to _MAX_TIME_SCALE
            step = np.fmax(ratio, 1.25) if not p.synchronize else np.fmax(ratio.max(), 1.25)
            scale = np.where(ok, scale, np.minimum(scale * step, _MAX_TIME_SCALE))
        # Not reached: the stretch grows at least 1.25x a round, to _MAX_TIME_SCALE in 31.
        raise TrajectoryError("could not fit the limits by stretching time", reason="internal")

    def _bisect(self, scale, misfit):
        """Peaks that do not shrink exactly as 1/k: bisect each joint's stretch between the
        largest that does not fit (misfit > 0) and the one that does, down to the smallest that
        fits (to _BISECTION_TOLERANCE)."""
        while ((misfit > 0) & (scale - misfit > _BISECTION_TOLERANCE * scale)).any():
            mid = np.where(misfit > 0, 0.5 * (misfit + scale), scale)
            _, _, ok = self.at(mid)
            scale, misfit = np.where(ok, mid, scale), np.where(ok, misfit, mid)
        return scale


def _raise_no_stretch(plan_input, candidate, ratio):
    """TrajectoryError: no stretch of time up to _MAX_TIME_SCALE fits; from rest, the blends'
    or the velocity limits'; from a moving start, the start state's (brake first)."""
    p = plan_input
    if not p.pinned:  # LSPB from rest: times far too short
        blends_misfit = candidate.blend_stretch is not None and bool(
            (candidate.blend_stretch > 1 + LIMIT_TOLERANCE).any())
        raise TrajectoryError(
            f"times: no stretch of time up to {_MAX_TIME_SCALE:g}x fits the "
            + ("blends" if blends_misfit else "velocity limits"),
            reason="infeasible_blend" if blends_misfit else "velocity_limit", field="times",
            value=float(ratio.max()))
    raise TrajectoryError(
        f"start_velocity: no stretch of time up to {_MAX_TIME_SCALE:g}x keeps the limits "
        f"from the start state (velocity {np.round(p.v_start, 6).tolist()} rad/s, "
        f"acceleration {np.round(p.a_start, 6).tolist()} rad/s^2); brake first",
        reason="start_state", field="start_velocity", value=float(ratio.max()))


def _stretch_ratio(candidate, v_max, a_max, stretch_blends, synchronize):
    """Per joint: the stretch of time that would bring its peaks to the limits (<= 1: it fits);
    if synchronize, the largest of all for every joint.

    For the polynomial methods, peaks scale as 1/k (velocity) and 1/k^2 (acceleration); LSPB keeps
    its blend acceleration (checked against the limit up front), so only velocity and the fit of
    its blends count there. Blends that do not fit raise unless `stretch_blends` (the times come
    from the limits, or the blends run at max_acceleration and on_limit is "scale").
    """
    blend_stretch = candidate.blend_stretch
    if blend_stretch is not None and (blend_stretch > 1 + LIMIT_TOLERANCE).any():
        if not stretch_blends:
            candidate.raise_if_infeasible()
        ratio = np.where(np.isfinite(blend_stretch), blend_stretch, 2.0).max(axis=0)
        if not synchronize:  # a joint whose blends fit is judged by its velocity as well
            fit = ratio <= 1 + LIMIT_TOLERANCE
            with np.errstate(invalid="ignore"):  # the others' slopes may be NaN
                ratio[fit] = np.maximum(ratio, candidate.limit_ratio(v_max, a_max, False))[fit]
        return alike(ratio, synchronize)
    if v_max.min() == np.inf and a_max.min() == np.inf:  # unlimited
        return np.zeros(len(v_max))
    return candidate.limit_ratio(v_max, a_max, synchronize)


def _raise_limit(candidate, v_max, a_max):
    """on_limit='reject': name the worst segment and joint, its peak and the limit."""
    for which, quantity, limit in ((0, "velocity", v_max), (1, "acceleration", a_max)):
        i, k, peak = candidate.worst(which, limit)
        if peak / limit[k] > 1 + LIMIT_TOLERANCE:
            unit = "rad/s" if quantity == "velocity" else "rad/s^2"
            # LSPB accelerates in its knots' blends
            where = f"segment {i} (knots {i}->{i + 1})" if quantity == "velocity" or \
                candidate.kind == "polynomial" else f"knot {i}"
            raise TrajectoryError(
                f"max_{quantity}: {where}, joint {k}: peak |{quantity}| {peak:.6g} {unit} "
                f"exceeds the limit {limit[k]:.6g} {unit} (on_limit='reject')",
                reason=f"{quantity}_limit", field=f"max_{quantity}", index=i, joint=k,
                value=peak, limit=float(limit[k]))
