"""LSPB moves too short to reach max_velocity (the triangular profile) plan in one pass, at the
exact minimum time (issue 12, item 4): a^2 T^2 - 4 a |dq| is 0 there and rounding used to make
it negative, a NaN blend, and so a scale-then-bisect of up to 37 `blends` calls."""

import numpy as np
import pytest

from trajectory_server import lspb
from trajectory_server.interpolation import plan


@pytest.fixture
def blends_calls(monkeypatch):
    calls = []
    original = lspb.blends

    def counted(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(lspb, "blends", counted)
    return calls


@pytest.mark.parametrize("seed", range(40))
def test_short_moves_plan_in_one_pass_at_the_minimum_time(seed, blends_calls):
    rng = np.random.default_rng(seed)
    joints = 7
    q = np.stack([rng.uniform(-1, 1, joints), np.zeros(joints)])
    q[1] = q[0] + rng.uniform(-0.3, 0.3, joints)
    v_max, a_max = rng.uniform(0.5, 3.0, joints), rng.uniform(2.0, 20.0, joints)
    traj = plan(q, None, method="lspb", max_velocity=v_max, max_acceleration=a_max)
    assert traj.time_scale == 1.0
    assert len(blends_calls) == 1
    # The exact minimum: triangular 2 sqrt(d / a) up to d = v^2 / a, else d / v + v / a.
    d = np.abs(q[1] - q[0])
    minimum = np.where(d <= v_max ** 2 / a_max, 2 * np.sqrt(d / a_max), d / v_max + v_max / a_max)
    assert traj.duration == pytest.approx(minimum.max(), rel=1e-12)
    slowest = int(np.argmax(minimum))
    assert traj.peak_acceleration[slowest] == pytest.approx(a_max[slowest], rel=1e-12)
    t = np.linspace(0, traj.duration, 2001)
    positions, velocities, _ = traj.sample(t)
    assert np.all(np.abs(velocities) <= v_max * (1 + 1e-12))
    np.testing.assert_allclose(positions[-1], q[1], rtol=0, atol=1e-12)


def test_a_blend_that_really_does_not_fit_still_raises():
    # 1 rad in 1 s needs |a| >= 4 rad/s^2 (a T^2 / 4 = d): 3.9 is refused, as before.
    with pytest.raises(ValueError) as error:
        plan([[0.0], [1.0]], [0.0, 1.0], method="lspb", blend_acceleration=3.9)
    assert error.value.reason == "infeasible_blend"
    plan([[0.0], [1.0]], [0.0, 1.0], method="lspb", blend_acceleration=4.0)  # the edge fits
