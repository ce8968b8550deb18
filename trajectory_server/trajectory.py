"""Trajectory: what `interpolation.plan` returns, a planned joint trajectory that samples.
Radians and seconds; numpy only."""

from functools import cached_property

import numpy as np


class Trajectory:
    """A planned trajectory of J joints. Radians and seconds.

    duration: seconds until the last joint arrives. time_scale: 1.0, or the uniform stretch that
    on_limit="scale" (or the limit fit of times=None with coupled segments) applied; with
    synchronize=False, the largest of the joints'. knot_times (N', J): when each joint passes
    each knot (N' = 2N-2 with LSPB pseudo via points, whose original waypoints are reached at
    their own given times). peak_velocity, peak_acceleration (J,): the exact peaks of |qd| and
    |qdd|.
    """

    def __init__(self, method, polynomial, knot_positions, knot_times, time_scale):
        self.method = method
        self._polynomial = polynomial
        self.knot_positions = knot_positions
        self.knot_times = knot_times
        self.time_scale = time_scale
        self.duration = float(knot_times[-1].max())

    @cached_property
    def _peaks(self):
        return self._polynomial.peaks()

    @property
    def peak_velocity(self):
        return self._peaks[0]

    @property
    def peak_acceleration(self):
        return self._peaks[1]

    def position_bounds(self):
        """(lowest, highest) (J,): bounds on each joint's position at any time, in radians."""
        return self._polynomial.position_bounds()

    def sample(self, t):
        """Position, velocity and acceleration at times t (K,) seconds, each (K, J).

        Before 0: the start state. At a joint's arrival (``duration`` when synchronized): the
        end state as planned (the last polynomial's end value, a given end velocity or
        acceleration included); after it, its final position, velocity 0, acceleration 0.
        """
        out = self._polynomial.sample(np.atleast_1d(np.asarray(t, dtype=float)))
        return out[:, 0], out[:, 1], out[:, 2]

    def polynomials(self, joint):
        """(breaks (M+1,), coefficients (M, D+1)) of one joint's position: on [breaks[m],
        breaks[m+1]] it is sum_k coefficients[m, k] (t - breaks[m])**k. The breaks are the
        joint's own where the joints' differ (LSPB blends, synchronize=False)."""
        breaks = self._polynomial.breaks
        return breaks if breaks.ndim == 1 else breaks[joint], self._polynomial.position[:, joint, :]
