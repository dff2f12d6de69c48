"""The sine orbit at r = 1 (analysis.orbit_search), the band-limited shift and
the transition reading of analysis.periodicity, and the verdict and cache
key of scripts/sine_periodicity.py.

References: closed forms (sines shifted by a fraction of a frame; stub orbits
whose scale and ln rho are linear in the frame count and in r), and the
simulator itself (its measured half period) in the one slow test.
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from analysis import orbit_search as osr
from analysis.periodicity import (PeriodicityRun, _shift_weights, periodicity_deviation,
                                  transition_verdict)

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "scripts"))
import sine_periodicity as sp  # noqa: E402


@pytest.mark.parametrize("f", [0.003, 0.05, 1 / 4.2, 0.45])
@pytest.mark.parametrize("frac", [0.1, 0.5, 0.77])
def test_shift_is_band_limited(f, frac):
    """A sine of f cycles a frame shifted by frac frames: the windowed sinc
    matches sin(2 pi f (m + frac) + 0.3) to 1e-12 (order-8 Lagrange: 6e-4 at
    4.2 frames a cycle)."""
    nodes, w = _shift_weights(frac)
    got = float(np.sum(w * np.sin(2 * np.pi * f * nodes + 0.3)))
    assert abs(got - math.sin(2 * math.pi * f * frac + 0.3)) < 1e-12


def test_deviation_of_a_fast_oscillation_is_at_rounding():
    """e_j = A sin(pi j / P) + B sin(71 pi j / P) is S-periodic by
    construction (B sin(71 pi j / P) flips sign every P frames too, 0.21
    cycles a frame): the deviation
    is below 1e-10 of the error."""
    P, lam, dt = 168.9, 0.07, 1 / 30
    j = np.arange(6000.0)
    e = 1e-4 * np.sin(np.pi * j / P) + 2e-4 * np.sin(71 * np.pi * j / P)
    ok, Pm, _f, last, rate, ratio = periodicity_deviation(e, j / P * lam / 2, lam, dt,
                                                          with_ratio=True)
    assert ok and abs(Pm - P) < 1e-9 and ratio < 1e-10


def _run(ratio, rate=0.0, converges=False, diverged=False, P=150.0):
    return PeriodicityRun(0.1, converges, P, 1.0, ratio, rate, 1000, diverged, ratio)


def test_transition_verdict_levels():
    """Near periodic below (< 1e-2 of the error, flat) and left above
    (>= 0.1, or diverged); between the levels: undecided, not agreeing."""
    assert transition_verdict(_run(5e-3), _run(0.5))
    assert transition_verdict(_run(5e-3), _run(math.inf, diverged=True))
    assert not transition_verdict(_run(5e-3), _run(0.05))           # undecided above
    assert not transition_verdict(_run(2e-2), _run(0.5))            # not near below
    assert not transition_verdict(_run(5e-3, rate=0.01), _run(0.5))  # growing below
    assert not transition_verdict(_run(5e-3), _run(math.nan))       # no reading above


def test_plus_one_verdict_uses_the_primary_orbit():
    """At a +1 crossing the upper run may converge on another orbit: the
    case agrees when it is off the primary's half period, not when it is on
    it; the lower run must be on the primary; unknown primary (None): the
    plain verdict."""
    lo, hi = _run(1e-5, converges=True, P=153.95), _run(1e-5, converges=True, P=155.86)
    on_lo = sp._on_primary(lo, 153.951)
    on_hi = sp._on_primary(hi, 155.576)          # 1.8e-3 apart: another orbit
    assert on_lo is True and on_hi is False
    assert sp._verdict(lo, hi, on_lo, on_hi)
    assert not sp._verdict(lo, hi, on_lo, True)  # settled on the primary above
    assert not sp._verdict(lo, hi, False, on_hi)  # below on another orbit
    assert not sp._verdict(lo, hi, None, None)   # plain: converges above
    assert sp._on_primary(lo, math.nan) is None
    assert sp._verdict(lo, hi, on_lo, on_hi, transition=True)


def test_cache_key_is_the_code_not_its_docstrings():
    """The cache key's code hash ignores docstrings and comments and moves
    with the code; the key of a job carries it (old lines without it are not
    reused)."""
    a = 'def f(x):\n    """doc"""\n    return x + 1  # one\n'
    b = 'def f(x):\n    """other doc"""\n    # a comment\n    return x + 1\n'
    c = 'def f(x):\n    """doc"""\n    return x + 2\n'
    assert sp._code_hash([a]) == sp._code_hash([b]) != sp._code_hash([c])
    key = sp._job_key(("perfect", {"force": 4.0}, 0.005))
    assert f'"code": "{sp._code_version()}"' in key


class _StubCount:
    """The orbit at a fixed count M on the curve scaled by r = M / P(k_d)
    (the speed independent of the scale), ln rho = a(k_d) + 40 (r - 1)."""

    def __init__(self, M, dead=()):
        self.M, self.dead = M, dead

    def solve(self, kd):
        if self.M in self.dead:
            raise ArithmeticError("no orbit (stub)")
        P = 150.3 + 100.0 * kd
        q = self.M / P
        lr = -1.0 + 5.0 * kd + 40.0 * (q - 1.0)
        return SimpleNamespace(q=q, log_rho=lr, neutral=1.0, residual=1e-13, frames=self.M,
                               multipliers=np.array([math.exp(lr)]), offset=np.zeros(self.M))


class _StubPair(osr._UnscaledOrbit):
    def __init__(self, lo, dead=()):
        self.lo, self.dead_counts, self.dead, self.orbs = lo, dead, set(), {}

    def _orbit(self, M):
        o = _StubCount(M, self.dead_counts)
        o.m = SimpleNamespace(N=10, T=1 / 300)
        self.orbs[M] = o
        return o


def test_unscaled_pair_interpolates_to_r_one():
    """With r and ln rho linear in the count, the interpolation to r = 1 is
    exact: ln rho = a(k_d) and the frames a half wavelength are P(k_d); the
    pair walks to the counts that bracket r = 1 (started 3 counts low)."""
    pair = _StubPair(lo=160)
    for kd in (0.12, 0.135, 0.15):
        u = pair.solve(kd)
        P = 150.3 + 100.0 * kd
        assert u.pair[0].q <= 1.0 < u.pair[1].q
        assert abs(u.log_rho - (-1.0 + 5.0 * kd)) < 1e-12
        assert abs(u.frames - P) < 1e-9
        assert abs(u.exponent - u.log_rho / (P * 10 / 300)) < 1e-12


def test_unscaled_pair_skips_one_lost_count_not_more():
    """One count without an orbit is skipped (the pair two counts apart); two
    are not: ArithmeticError (no reading of the unscaled curve)."""
    kd = 0.135                                   # P = 163.8: counts 163, 164
    u = _StubPair(lo=163, dead=(164,)).solve(kd)
    assert (u.pair[0].frames, u.pair[1].frames) == (163, 165)
    assert abs(u.log_rho - (-1.0 + 5.0 * kd)) < 1e-12
    with pytest.raises(ArithmeticError):
        _StubPair(lo=163, dead=(164, 165)).solve(kd)


def test_unscaled_pair_with_both_upper_counts_lost_raises_without_solving():
    """Counts 164 and 165 lost above the pair's lower count 163: no later
    call can pair (the upper count is tried only within two counts of the
    lower one, which only steps down), so it raises the same error without
    solving any count; a pair with one upper count left still solves."""
    calls = []

    class _Counted(_StubPair):
        def _orbit(self, M):
            calls.append(M)
            return super()._orbit(M)

    pair = _Counted(lo=163, dead=(164, 165))
    with pytest.raises(ArithmeticError) as first:
        pair.solve(0.135)
    assert calls and pair.dead == {164, 165}
    del calls[:]
    with pytest.raises(ArithmeticError) as again:
        pair.solve(0.13)
    assert calls == [] and pair.dead == {164, 165}
    assert str(again.value) == str(first.value).replace("0.135", "0.13")
    one = _Counted(lo=163, dead=(164,))
    assert one.solve(0.135).pair[1].frames == 165 and one.dead == {164}


@pytest.mark.slow
def test_primary_orbit_half_period_against_the_simulator():
    """Slow (~20 s idle: the orbit continued over 2 % in k_d at two counts,
    two 400 s simulator runs).  Perfect user, c_tau 0.3, 4 N, two frames of
    latency (a +1 crossing at 0.07096): below it the simulator's measured
    half period equals the primary orbit's at r = 1 (153.93 against 153.95
    frames at k_d 0.0706); 1 % above it the simulator settles on another
    orbit (155.86 against the primary's 155.58 frames: 1.8e-3 apart), which
    the periodicity verdict alone reads as converged."""
    from analysis.periodicity import periodicity_bracket
    from analysis.validate import ValidationCase
    from models.params import paper_design

    keys = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
            "sensor_latency", "error_scale")
    kw = {k: paper_design("path", "perfect")[k] for k in keys}
    kw.update(c_tau=0.3, force=4.0, sensor_latency=2 / 30, servo_delay=0.0)
    kds = [0.0706, 0.07167]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        # steps of 0.5 % (one step of 1.5 % past the +1 crossing is not continued)
        prim = osr.sine_primary_frames("perfect", [0.0706, 0.07096, 0.07131, 0.07167], **kw)
        prim = [prim[0], prim[3]]
        case = ValidationCase.make("path", "perfect", label="t", **kw)
        # a nominal slow rate: the horizon is the cap, 12 000 frames (400 s)
        runs = periodicity_bracket([case, case], kds, rel=1e-12, rate_ref=[-1e-4, -1e-4],
                                   max_frames=12000)
    lo, hi = runs[0][0], runs[1][0]
    assert lo.converges and hi.converges
    assert sp._on_primary(lo, prim[0].frames) is True
    assert sp._on_primary(hi, prim[1].frames) is False
    assert abs(hi.half_period_frames / prim[1].frames - 1) > 1e-3
