"""The fastest-convergence objective of recommend_kd: the fixture error's settling.

References independent of analysis.design._settle_radius:

* a closed form with a root ``k_d`` does not move: the path at the servo rate
  without delays, the operator's corrective gain 0 and a 1 Hz force filter.
  The filter's state is driven by the operator's force only, so the closed
  loop is upper triangular, ``p(z) = (z - beta)(z - 1 + T a)`` with ``beta =
  exp(-2 pi f_c T)`` at every ``k_d``; with the factor ``(z - beta)`` removed by
  hand the error mode is ``1 - T a`` (``a = c (1 - c_tau) F s g``), and the
  minimax design over ``[F_1, F_2]`` is ``T (a_1 + a_2) = 2`` (tests/test_design.py);
* the simulated step response of the closed loop (``x+ = A x + B``,
  ``e_m = C x``) for the settling time on the cone with an arm and a virtual
  mass, whose slowest root (0.9997) hardly shows in the error.
"""

import math

import numpy as np
import pytest

import symbolic
from analysis import recommend_kd
from analysis.design import OBJECTIVE, _rho, _settle_radius
from analysis.stability import _design

T = 1.0 / 300.0
S = 22360.679774997898              # the path's error scale
A_PER_F = 0.004 * (1 - 0.3) * S     # a / (F g), 1/(N s)
FILTERED = dict(servo_delay=0.0, sensor_period=T, sensor_latency=0.0, human_gain=0.0,
                human_delay=0.0, force_filter_hz=1.0)
BETA = math.exp(-2 * math.pi * 1.0 * T)


def _kd_for(Ta, F):
    g = Ta / (T * A_PER_F * F)
    return g / (1.0 + g)


def test_filter_root_divides_out_and_is_not_in_the_objective():
    kw = _design("path", "human", FILTERED, func="test", exclude=("k_d",))
    F = np.array([1.0, 2.0, 4.0])
    g = np.array([0.002, 0.01, 0.03, 0.05])
    Ta = T * A_PER_F * F[None, :] * g[:, None]
    # the factor (z - beta) at every k_d: beta is a closed-loop root throughout
    A = symbolic.plant_arrays("path", "human", kind="closed", k_d=(g / (1 + g))[:, None],
                              **dict(kw, force=F[None, :])).A
    ev = np.linalg.eigvals(A)
    assert np.all(np.min(np.abs(ev - BETA), axis=-1) < 1e-12)
    # every root (old objective): max(|1 - T a|, beta); the settling radius: the
    # error mode alone, |1 - T a| (one mode, residue = the step's final value)
    assert _rho("path", "human", kw, F, g) == pytest.approx(np.maximum(np.abs(1 - Ta), BETA),
                                                            abs=1e-12)
    assert _settle_radius("path", "human", kw, F, g) == pytest.approx(np.abs(1 - Ta), rel=1e-9)


def test_recommend_kd_designs_the_error_mode_not_the_filter_root():
    # forces 1-2 N, GM 1.2: the minimax of |1 - T a| is T (a_1 + a_2) = 2 (rho 1/3);
    # every root would tie at beta = 0.9793 over a range of k_d (degenerate)
    d = recommend_kd("path", "human", force_range=(1.0, 2.0), min_gain_margin=1.2,
                     min_phase_margin_deg=45.0, n_forces=2, **FILTERED)
    assert d.feasible and d.binding == "convergence"
    assert d.k_d == pytest.approx(_kd_for(4.0 / 3.0, 2.0), rel=1e-6)
    assert d.settling_time_s == pytest.approx(T * math.log(100) / math.log(3.0), rel=1e-5)
    assert d.spectral_radius == pytest.approx(BETA, rel=1e-12)      # reported, every root
    assert d.convergence_time_s > 10 * d.settling_time_s
    assert d.objective == OBJECTIVE
    kw = _design("path", "human", FILTERED, func="test", exclude=("k_d",))
    g = d.k_d / (1 - d.k_d)
    flat = _rho("path", "human", kw, np.array([1.0, 2.0]), np.array([0.8 * g, g]))
    assert np.ptp(np.max(flat, axis=1)) < 1e-12                     # the old objective's tie


def _step(task, kd, op, kw, n):
    d = _design(task, "human", dict(kw, **op), func="test", exclude=("k_d",))
    pa = symbolic.plant_arrays(task, "human", kind="closed", k_d=kd, **d)
    A, B, C = pa.A, pa.B[:, 0], pa.C[0]
    x, e = np.zeros(A.shape[0]), np.empty(n)
    for k in range(n):
        e[k] = C @ x
        x = A @ x + B
    ess = C @ np.linalg.solve(np.eye(A.shape[0]) - A, B)
    return e, ess, pa.dt, float(np.max(np.abs(np.linalg.eigvals(A))))


def test_cone_box_design_settles_the_error_not_the_arm_oscillation():
    # the cone with a virtual mass over an arm-mass range (heavy stiff arm): its
    # slowest root (0.9997, k_d slows it slightly) drove the old objective to k_d ~ 0
    kw = dict(lever_arm=0.1, virtual_mass=0.0308271, arm_damping=50.0, arm_stiffness=1000.0)
    d = recommend_kd("rcm", "human", arm_mass=(0.5, 3.0), force_range=(0.4, 0.4), n_forces=2,
                     min_phase_margin_deg=None, **kw)
    assert d.feasible and d.certified and d.k_d > 0.5
    assert d.binding in ("convergence", "gain margin")
    assert d.spectral_radius > 0.9997 and d.convergence_time_s > 30 * d.settling_time_s
    fixed = _design("rcm", "human", dict(kw, arm_mass=3.0), func="test", exclude=("k_d",))
    g = d.k_d / (1 - d.k_d)
    every = _rho("rcm", "human", fixed, np.array([0.4]), np.array([1e-3, g]))[:, 0]
    assert every[1] > every[0]          # every root: slower at the design than at k_d ~ 0
    # the simulated step response settles within 1 % of its final value by the
    # reported time, at every sampled arm, and not much before it (the envelope is tight)
    last = []
    for m in (0.5, 1.75, 3.0):
        e, ess, dt, rho = _step("rcm", d.k_d, dict(arm_mass=m), dict(kw, force=0.4), 2000)
        assert rho > 0.9997 or m < 3.0      # the heavy arm's slow oscillation is there
        out = np.nonzero(np.abs(e - ess) > 0.01 * abs(ess))[0]
        last.append((out.max() + 1) * dt)
    assert max(last) <= d.settling_time_s * (1 + 1e-9)
    assert max(last) >= 0.5 * d.settling_time_s
