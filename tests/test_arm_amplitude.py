"""The operator's arm at the tick rate: the linear tick model against the
simulator, tick by tick at small amplitude, and the law's amplitude limit.

Reference: the simulator (models.simulate, canonical straight path, sensor
every tick with one tick of latency) is an independent implementation of
the loop; the linear model is symbolic.plant_arrays.  At 1 kg, 50 N s/m,
100 N/m the two agree to rounding once the error is small, and the
simulator's divergence from 1e-4 m is the nonlinear law (eq. 11's ||f||
and the projection on D_g), driven by the arm's mass term M/T^2 = 9e4 N/m,
not a wrong linear model.
"""

import numpy as np
import pytest
from _programs import run_program

import symbolic
from models.params import paper_design
from models.simulate import simulate
from models.users import HumanModel

T = 1 / 300
TICK = dict(sensor_period=T, sensor_latency=T)
ARM = (1.0, 50.0, 100.0)
_KEYS = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
         "sensor_latency", "human_gain", "human_delay", "error_scale")


def _linear(k_d, arm=ARM):
    p = paper_design("path", "human")
    p.update(TICK)
    pa = symbolic.plant_arrays("path", "human", k_d=k_d, arm_mass=arm[0],
                               arm_damping=arm[1], arm_stiffness=arm[2],
                               **{k: p[k] for k in _KEYS})
    return pa, np.asarray(pa.A)


def _run(k_d, e0, duration, arm=ARM, stride=1):
    r = simulate("path", "human", canonical=True,
                 human=HumanModel.canonical().with_arm(*arm), k_d=k_d,
                 initial_error=e0, duration=duration, record_stride=stride,
                 divergence_bound=1.0, progress=False, **TICK)
    return r, np.asarray(r.errors)


def test_simulator_errors_obey_the_linear_tick_model_at_small_amplitude():
    # e[k+2] = e[k+1] + T (row of v of A) . (e[k], e[k-1], ..., e[k-m]) on
    # the simulator's recorded errors, once the history is all real ticks
    k_d = 0.55
    pa, A = _linear(k_d)
    assert pa.state_names[:3] == ("e", "v[k-1]", "e[k-1]")
    m = A.shape[0] - 2
    r, e = _run(k_d, 1e-9, 0.5)
    e = e.ravel()
    worst = 0.0
    for k in range(m, e.size - 2):
        x = np.concatenate([[e[k], 0.0], e[k - 1:k - m - 1 if k > m else None:-1]])
        pred = e[k + 1] + T * (A[1] @ x)
        worst = max(worst, abs(e[k + 2] - pred) / np.abs(e[k - 3:k + 3]).max())
    assert worst < 1e-9


@pytest.mark.parametrize("k_d, e0", [(0.55, 1e-9), (0.64, 1e-10), (0.67, 1e-12)])
def test_small_amplitude_growth_rate_is_the_spectral_radius(k_d, e0):
    # the envelope's growth per tick over the second half of the run equals
    # ln rho(A) (rho 0.913, 0.979 inside the linear stable set [0, 0.657);
    # 1.018 outside): the boundary of the linear model is the simulator's
    # at small amplitude
    _, A = _linear(k_d)
    rate = np.log(np.abs(np.linalg.eigvals(A)).max())
    r, e = _run(k_d, e0, 1.5)
    assert not r.diverged.any()
    env = np.array([np.abs(e[i:i + 30]).max() for i in range(0, e.shape[0] - 30, 30)])
    h = len(env) // 2
    got = np.log(env[-1] / env[h]) / ((len(env) - 1 - h) * 30)
    assert got == pytest.approx(rate, rel=0.05, abs=1e-3)
    assert np.sign(got) == np.sign(rate)


def test_heavy_arm_diverges_from_finite_amplitude_inside_the_linear_set():
    # k_d = 0.55, rho 0.913 < 1: 1e-5 m decays (by more than 1e6 in 1 s);
    # 1e-4 m diverges (|e| > 1 m, in about 70 ticks): the arm's normal
    # force M/T^2 (e[k] - 2 e[k-1] + e[k-2]) reaches a few N against the
    # 2 N push, where eq. (11) is no longer linear in the error.  Half the
    # mass halves that force: 0.5 kg decays from 1e-4 m.
    _, A = _linear(0.55)
    assert np.abs(np.linalg.eigvals(A)).max() < 0.92
    r, e = _run(0.55, np.array([1e-5, 1e-4]), 1.0, stride=10)
    assert list(r.diverged) == [False, True]
    assert abs(e[-1, 0]) < 1e-11
    r, e = _run(0.55, 1e-4, 1.0, arm=(0.5, 50.0, 100.0), stride=10)
    assert not r.diverged.any() and abs(e[-1]).max() < 1e-10


def test_stable_sets_with_an_arm_say_the_stability_is_local():
    """The measured amplitude limit above (1e-4 m at 1 kg) is carried in the
    result's note and the printout, not only in a docstring; without an arm
    the note does not carry it."""
    from analysis.stability import ARM_CAVEAT, stable_kd_intervals

    arm = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)
    assert ARM_CAVEAT in stable_kd_intervals("path", "human", **arm).note
    assert ARM_CAVEAT in stable_kd_intervals(
        "path", "human", sensor_period=1 / 300, sensor_latency=1 / 300,
        arm_mass=(0.5, 0.6), arm_damping=6.45, arm_stiffness=135.0).note
    assert ARM_CAVEAT not in stable_kd_intervals("path", "human").note
    # stable_kd.py's main() in this process (tests/_programs.py)
    r = run_program("stable_kd.py", "--task", "path", "--user", "human", "--arm-mass",
                    "0.554", "--arm-damping", "6.45", "--arm-stiffness", "135")
    assert r.returncode == 0, r.stderr
    assert "NOTE: with the operator's arm, stable means locally" in r.stdout


def test_the_basin_is_set_by_the_rotated_direction_rendering_the_arm_force():
    """Why the basin shrinks with the mass.  At an error e the closed-loop
    direction D_g of eq. (11) turns towards the error normal by phi, tan phi
    = g s e (45 deg at 1/(g s) = 3.7e-5 m at k_d 0.55), so the normal force
    (the arm's) is rendered with the compliance c (c_tau + (1 - c_tau)
    sin^2 phi) instead of the linear model's c c_tau.  The arm's own loop
    (k_d = 0, symbolic.plant_arrays) is unstable above c_tau = 0.48 at 1 kg,
    50 N s/m, 100 N/m (0.90 at 0.5 kg): the rotation pushes it there.  With
    the normal force rendered at c c_tau (the push still through the full
    law, its direction saturation included) the 1 kg arm decays from 1e-3 m
    where the law diverges from 1e-4 m."""
    import importlib

    import models.fixture as fx

    def arm_loop_radius(c_tau, arm):
        p = paper_design("path", "human")
        p.update(TICK, c_tau=c_tau)
        A = symbolic.plant_arrays("path", "human", k_d=0.0, arm_mass=arm[0],
                                  arm_damping=arm[1], arm_stiffness=arm[2],
                                  **{k: p[k] for k in _KEYS}).A
        return np.abs(np.linalg.eigvals(np.asarray(A))).max()

    assert arm_loop_radius(0.3, ARM) < 1 < arm_loop_radius(1.0, ARM)
    assert arm_loop_radius(0.47, ARM) < 1 < arm_loop_radius(0.49, ARM)
    assert arm_loop_radius(0.89, (0.5, 50.0, 100.0)) < 1 < arm_loop_radius(
        0.91, (0.5, 50.0, 100.0))
    core = importlib.import_module("models.simulate.core")
    law = core._velocity_single

    def normal_at_c_ctau(f, d, c, c_tau, k_d, terms=None):
        if terms is None:
            return law(f, d, c, c_tau, k_d, terms)
        ft = terms[0] * fx._dot_c(terms[0], f)  # the push (along D)
        return law(ft, d, c, c_tau, k_d, terms) + (c * c_tau) * (f - ft)

    r, e = _run(0.55, np.array([1e-4, 1e-3]), 3.0, stride=10)
    assert r.diverged.all()
    core._velocity_single = normal_at_c_ctau
    try:
        r, e = _run(0.55, np.array([1e-4, 1e-3]), 3.0, stride=10)
    finally:
        core._velocity_single = law
    assert not r.diverged.any() and (np.abs(e[-1]) < 1e-12).all()
