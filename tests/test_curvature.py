"""The frozen-curvature model of the path (analysis/curvature.py).

References: the exact straight-path boundary of analysis.stability (the
lifted sympy plant, an independent construction of the kappa = 0 limit of
the tick-level model); the fixture law itself (models.fixture_velocity) on a
circle for the closed-form rates; the small-turn limit of the forced offset;
and the full simulator's twin-run boundary on the sine path
(validate_boundaries(model="full")).
"""

import math

import numpy as np
import pytest

from analysis.curvature import (
    _law_true_push,
    _rates,
    _rates_true_push,
    frozen_curvature_boundary,
    sine_curvature_shift,
    tick_ages,
)
from analysis.stability import stable_kd_intervals
from analysis.validate import ValidationCase, validate_boundaries
from models.fixture import fixture_velocity
from models.params import paper_design

CREST = 35e-3 * (2 * math.pi / 70e-3) ** 2   # A k^2 of the paper's sine (1/m)


def _design(user, **kw):
    d = paper_design("path", user)
    d.pop("k_d")
    d.update(kw)
    return d


@pytest.mark.parametrize("user,kw", [
    ("perfect", {}),
    ("human", {}),
    ("perfect", dict(servo_delay=0.0, sensor_latency=0.0)),
    ("perfect", dict(servo_delay=3 / 300, sensor_latency=2 / 30, c_tau=0.6)),
    ("perfect", dict(sensor_period=1 / 300, sensor_latency=1 / 300)),
])
def test_straight_limit_is_the_exact_boundary(user, kw):
    """kappa = 0: the tick-level monodromy gives the lifted plant's k_d*."""
    d = _design(user, **kw)
    b = frozen_curvature_boundary(0.0, user, **d)
    kd = stable_kd_intervals("path", user, **d).intervals[0][1]
    assert b.kd_star == pytest.approx(kd, abs=1e-9)
    assert b.log_shift == pytest.approx(0.0, abs=1e-8)
    np.testing.assert_allclose(b.input_factor, 1.0, atol=1e-12)


@pytest.mark.parametrize("ct", [0.0, 0.3, 0.6])
def test_rates_are_the_fixture_law_on_a_circle(ct):
    """e'/V and the closest point's speed from models.fixture_velocity."""
    rng = np.random.default_rng(4)
    F, c, s = 2.0, 0.004, 22360.68
    for _ in range(20):
        eps, delta = rng.uniform(-0.8, 0.8), rng.uniform(-0.4, 0.4)
        g = 0.2
        # circle about the origin, moving anticlockwise; the sample at angle
        # 0 (outward normal n_m, tangent t_m), the tool now at angle delta
        t_m, n_m = np.array([0.0, 1.0]), np.array([1.0, 0.0])
        e_m = eps / (g * s)                      # positive outside the circle
        u = -s * e_m * n_m                       # to the path, in error units
        v = fixture_velocity(F * t_m, t_m, u, c=c, c_tau=ct, k_d=g / (1 + g))
        n = np.array([math.cos(delta), math.sin(delta)])
        t = np.array([-math.sin(delta), math.cos(delta)])
        nr, _, _, _ = _rates(eps, delta, ct)
        assert v @ n / (c * F) == pytest.approx(nr, abs=1e-12)
        # closest point's speed (kappa e = 0) by finite difference of the rates
        h = 1e-6
        w_fd = 0.0
        for sg in (1, -1):
            vv = fixture_velocity(F * t_m, t_m, -s * ((eps + sg * h) / (g * s)) * n_m,
                                  c=c, c_tau=ct, k_d=g / (1 + g))
            w_fd += sg * (vv @ t) / (c * F) / (2 * h)
        assert _rates(eps, delta, ct)[3] == pytest.approx(w_fd, abs=1e-7)
        # the canonical operator pushes along the current tangent t instead
        vt = fixture_velocity(F * t, t_m, u, c=c, c_tau=ct, k_d=g / (1 + g))
        nt, st = _law_true_push(eps, np.array(delta), ct)
        assert vt @ n / (c * F) == pytest.approx(float(nt), abs=1e-12)
        assert vt @ t / (c * F) == pytest.approx(float(st), abs=1e-12)
        # at delta = 0 the two pushes coincide: the rate, its slope in eps and
        # the speed's slope agree (the turn's slope does not: that push turns)
        tp, an = _rates_true_push(eps, np.array(0.0), ct), _rates(eps, 0.0, ct)
        np.testing.assert_allclose([tp[0], tp[1], tp[3]], [an[0], an[1], an[3]], atol=1e-8)


def test_small_turn_offset_and_even_in_curvature():
    """epsilon_0 -> tan(Delta)/(1 - c_tau) and ln shift ~ kappa^2 for small bends."""
    d = _design("perfect", c_tau=0.3)
    b1 = frozen_curvature_boundary(CREST / 40, "perfect", **d)
    b2 = frozen_curvature_boundary(CREST / 20, "perfect", **d)
    assert b1.steady_epsilon == pytest.approx(
        math.tan(b1.mean_turn_rad) / 0.7, rel=2e-3)
    assert b2.log_shift / b1.log_shift == pytest.approx(4.0, rel=0.05)


def test_crest_turn_is_curvature_speed_delay():
    """0.12 rad at the crest at 2 N: kappa c F T (d + L N + N/2)."""
    d = _design("perfect")
    b = frozen_curvature_boundary(CREST, "perfect", **d)
    tau = d["servo_period"] * (1 + 10 + 5)
    assert b.mean_turn_rad == pytest.approx(CREST * 0.008 * tau, rel=1e-12)
    assert 0.119 < b.mean_turn_rad < 0.121
    assert b.turn_feedback_per_s == pytest.approx(0.008 ** 2 * CREST ** 2 * tau, rel=1e-12)


def test_bad_input():
    d = _design("perfect")
    with pytest.raises(ValueError, match="curvature"):
        frozen_curvature_boundary(-1.0, "perfect", **d)
    with pytest.raises(TypeError, match="unknown keyword"):
        frozen_curvature_boundary(1.0, "perfect", colour=1, **d)
    with pytest.raises(ValueError, match="terms"):
        frozen_curvature_boundary(1.0, "perfect", terms=("offset", "spin"), **d)
    with pytest.raises(ValueError, match="hold the bend"):
        frozen_curvature_boundary(CREST * 40, "perfect", **d)
    with pytest.raises(ValueError, match="n_points"):
        sine_curvature_shift("perfect", n_points=3, **d)
    with pytest.raises(ValueError):
        tick_ages(1, 0, 1)


@pytest.mark.slow
def test_operator_prediction_against_the_full_simulator_record():
    """The canonical operator on the sine: paper_figs/validation_extras.csv
    records +4.0e-4 in ln g at the paper's design (resolution 2e-3); the
    frozen model must stay within that resolution."""
    d = _design("human")
    pred = sine_curvature_shift("human", **d).log_shift
    assert abs(pred - 4.0e-4) < 2e-3


@pytest.mark.slow
def test_sine_prediction_against_the_full_simulator():
    """The quasi-static average against twin runs of the full simulator.

    c_tau = 0.6, 1 N, two frames of latency: the simulator's boundary lies
    +0.51 % above the straight one in g (validation_full.csv); the frozen
    model must give it to within the run's resolution plus 10 %.  The twin
    runs alone (``floquet=False``: the case resolved by their growth-rate
    check; the Floquet reference, nan here, is test_floquet's and
    test_orbit_floquet's): the simulated boundary is the same number with
    and without it.
    """
    case = ValidationCase.make("path", "perfect", c_tau=0.6, force=1.0,
                               sensor_latency=2 / 30, servo_delay=0.0)
    res = validate_boundaries([case], model="full", resolution=0.005, floquet=False)
    c = res.cases[0]
    assert c.resolved and c.estimate == "interpolated"
    g = lambda k: k / (1 - k)  # noqa: E731
    sim = math.log(g(c.simulated_boundary) / g(c.linear_boundary))
    pred = sine_curvature_shift("perfect", **case.design()).log_shift
    assert sim > 0.002          # the bend is measurable in this case
    assert abs(pred - sim) <= c.resolution_g + 0.1 * abs(sim)
