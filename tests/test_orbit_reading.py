"""The end of the orbit's stable window (analysis.orbit_floquet.orbit_boundary)
and the simulator's periodicity verdict on its flat floor (fast, closed forms).

References: stub orbits whose ``ln rho`` is a closed-form function of
``ln g`` (the search must return its zero to ``xtol``, or the last point of
an orbit that stops existing to ``lost_tol``), the multiplier's argument
(+1, -1, e^{i a}), a branch linear in ``ln g`` (the secant predictor is
exact on it), and closed-form error sequences for the verdict.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from analysis import orbit_floquet as of
from analysis.periodicity import periodicity_deviation


def _expit(x):
    return math.exp(x) / (1 + math.exp(x))


def _logit(k):
    return math.log(k / (1 - k))


class _StubOrbit:
    """``ln rho = f(ln g)``; no orbit (ArithmeticError) above ``exists_below``."""

    def __init__(self, f, exists_below=math.inf, angle=1.0):
        self.f, self.top, self.angle = f, exists_below, angle
        self.calls = 0

    def solve(self, kd):
        self.calls += 1
        x = _logit(kd)
        if x > self.top:
            raise ArithmeticError("no periodic orbit found (stub)")
        lr = self.f(x)
        rho = math.exp(lr)
        return SimpleNamespace(k_d=kd, log_rho=lr, rho=rho, frames=100, neutral=1.0,
                               residual=0.0,
                               multipliers=np.array([rho * np.exp(1j * self.angle)]))


def _search(stub, start, **kw):
    return of.orbit_boundary(None, "perfect", start_kd=start, _orbit=stub, **kw)


def test_crossing_found_to_xtol_with_its_kind():
    """ln rho = 3 (x - x*): the crossing is x* (closed form) to xtol, with
    the complex pair's reading."""
    xs = _logit(0.2)
    b = _search(_StubOrbit(lambda x: 3 * (x - xs)), 0.19, xtol=1e-9)
    assert b.kind == "crossing"
    assert abs(_logit(b.kd_star) - xs) < 1e-8
    assert b.bracket[0] < 0.2 < b.bracket[1]
    assert b.log_rho_bracket[0] < 0 < b.log_rho_bracket[1]
    assert "Neimark-Sacker" in b.bifurcation


def test_steep_crossing_with_no_orbit_far_past_it():
    """ln rho = 2000 (x - x*) and no orbit 0.002 past x* (Newton fails far
    past a steep crossing): the halving from the last stable point finds an
    unstable orbit before the gap closes, and the crossing is x*."""
    xs = _logit(0.5119)
    b = _search(_StubOrbit(lambda x: 2000 * (x - xs), exists_below=xs + 0.002), 0.505,
                xtol=1e-9)
    assert b.kind == "crossing"
    assert abs(_logit(b.kd_star) - xs) < 1e-8


def test_orbit_lost_reported_as_such():
    """Stable everywhere (ln rho = -0.3 - 0.1 x, < 0 there) and no orbit above x_l: the window
    ends with kind 'orbit lost' at the last orbit found, within lost_tol of
    x_l, and says it is not a proof of non-existence."""
    xl = _logit(0.1803)
    b = _search(_StubOrbit(lambda x: -0.3 - 0.1 * x, exists_below=xl), 0.17, lost_tol=1e-5)
    assert b.kind == "orbit lost"
    assert _logit(b.bracket[0]) <= xl < _logit(b.bracket[1])
    assert _logit(b.bracket[1]) - _logit(b.bracket[0]) <= 1e-5
    assert b.kd_star == b.bracket[0]
    assert math.isnan(b.log_rho_bracket[1])
    assert "not a proof" in b.bifurcation and "not proved" in b.proved


def test_unstable_start_steps_down():
    """Started 10 % above the crossing (ln rho = x - x* > 0 there): the
    search steps down to a stable orbit and returns x*."""
    xs = _logit(0.3)
    b = _search(_StubOrbit(lambda x: x - xs), _expit(xs + 0.1), xtol=1e-9)
    assert b.kind == "crossing" and abs(_logit(b.kd_star) - xs) < 1e-8


def test_no_stable_orbit_raises():
    with pytest.raises(ArithmeticError, match="no stable periodic orbit"):
        _search(_StubOrbit(lambda x: 1.0), 0.2, max_expand=3)


@pytest.mark.parametrize("mu,start", [
    (1.0 + 0j, "+1 of the half-period map: fold"),
    (-1.0 + 0j, "-1 of the half-period map: symmetry-breaking pitchfork"),
    (complex(math.cos(1.1), math.sin(1.1)),
     "complex pair of the half-period map (angle 1.1 rad): Neimark-Sacker")])
def test_multiplier_kind(mu, start):
    assert of._multiplier_kind(mu).startswith(start)


def test_branch_check_on_a_linear_branch_and_a_jump():
    """The secant predictor is exact on X(lg) = a + b lg: accepted; the same
    point moved by sqrt(h) (another orbit near a bifurcation): refused."""
    o = of._Orbit.__new__(of._Orbit)
    o.M = 100
    o.sc = np.ones(3)
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.2])
    o.branch = [(lg, a + b * lg, 1.0 + 0.01 * lg, 100) for lg in (-1.50, -1.49)]
    lg = -1.48
    assert o._on_branch(lg, a + b * lg, 1.0 + 0.01 * lg)
    assert not o._on_branch(lg, a + b * lg + math.sqrt(0.01) * 0.1, 1.0 + 0.01 * lg)
    o.M = 101                          # another frame count: no history to check
    assert o._on_branch(lg, a + b * lg + 1.0, 1.0)


def test_periodicity_flat_floor_converges_growth_does_not():
    """A converged run ends on a flat interpolation/rounding floor 1e-4 to
    1e-6 of its offset (measured at c_tau 0.6, 4 N, 1-2 frames of latency):
    e_j = A sin(pi j / P) + 1e-5 0.99^j cos(0.4 j) + 1e-8 cos(0.7 j) converges
    (ratio ~5e-5, slope 0); the same floor growing at 0.05 /s does not."""
    P, lam, dt = 37.3, 0.07, 1 / 30
    j = np.arange(3000.0)
    along = j / P * lam / 2
    base = 4e-4 * np.sin(np.pi * j / P) + 1e-5 * 0.99 ** j * np.cos(0.4 * j)
    ok, _P, _f, last, rate = periodicity_deviation(base + 1e-8 * np.cos(0.7 * j), along,
                                                   lam, dt)
    assert ok and abs(rate) < 1e-3
    grow = 1e-8 * np.exp(0.05 * j * dt - 0.05 * 3000 * dt) * np.cos(0.7 * j)
    ok, _P, _f, last, rate = periodicity_deviation(base + grow, along, lam, dt)
    assert not ok and abs(rate - 0.05) < 0.005


@pytest.mark.slow
def test_hard_case_orbit_lost_and_the_simulator_agrees():
    """Slow (~1 min: the orbit's continuation over 5 % in k_d and a 400 s
    simulator run).  Perfect user, c_tau 0.6, 4 N, one frame of latency, one
    tick of servo delay (a case the previous orbit search left without a
    boundary): the orbit stays stable above the straight path's boundary
    (0.17189) until it is lost (0.180341, rho 0.73 there); the simulator
    itself (analysis.periodicity, nothing of the orbit model in the verdict)
    settles on a periodic orbit 1 % below and not 1 % above, where its
    motion is quasi-periodic (deviation 0.1-0.5 of the error)."""
    from analysis.periodicity import periodicity_bracket
    from analysis.stability import stable_kd_intervals
    from analysis.validate import ValidationCase

    kw = dict(c_tau=0.6, force=4.0, sensor_latency=1 / 30)
    b = of.sine_orbit_boundary("perfect", xtol=1e-4, **kw)
    straight = stable_kd_intervals("path", "perfect", **kw).intervals[0][1]
    assert b.kind == "orbit lost" and b.at_star.rho < 1
    assert b.kd_star > 1.03 * straight
    case = ValidationCase.make("path", "perfect", **kw)
    ((lo, hi),) = periodicity_bracket([case], [b.kd_star], rel=0.01, rate_ref=[-1e-4],
                                      max_frames=12000)
    assert lo.converges and not hi.converges


def test_newton_failing_inside_the_bracket_narrows_it():
    """No orbit in a small gap inside the bracket (stub: ArithmeticError for
    x in (x* - 1e-7, x* + 1e-7), which the secant search does not meet and
    brentq does) makes brentq fail: the result is the
    narrowest bracket of evaluated points around x* (ln rho = 3 (x - x*)),
    its midpoint, never a point outside it."""
    xs = _logit(0.2)

    class _Gap(_StubOrbit):
        def solve(self, kd):
            if abs(_logit(kd) - xs) < 1e-7:
                raise ArithmeticError("no periodic orbit found (stub gap)")
            return super().solve(kd)

    b = _search(_Gap(lambda x: 3 * (x - xs)), 0.19, xtol=1e-9)
    lo, hi = (_logit(k) for k in b.bracket)
    assert b.kind == "crossing" and lo < xs < hi and b.log_rho_bracket[0] < 0 < b.log_rho_bracket[1]
    assert abs(_logit(b.kd_star) - 0.5 * (lo + hi)) < 1e-12
