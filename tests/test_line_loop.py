"""The straight path's frame loop for the canonical operator
(models/simulate/line.py) against the generic tick loop it replaces
(models/simulate/core.py ``_run_path``, selected with
``models.simulate.run._FAST_LINE = False``): bitwise equal, as the frame
loop of the displayed operator (tests/test_simulate.py)."""

import importlib

import numpy as np
import pytest

from models.simulate import simulate
from models.operators import ArmSchedule, Impedance
from models.tasks import LinePath
from models.users import HumanModel

_sim = importlib.import_module("models.simulate.run")
_core = importlib.import_module("models.simulate.core")
_T = 1 / 300

_CASES = {
    "validation round": dict(k_d=np.linspace(0.1, 0.3, 12), initial_error=1e-6,
                             duration=1.5),
    "latency, long delay, gains, partial last frame": dict(
        k_d=[0.1, 0.2], initial_error=1e-6, duration=1.01, sensor_latency=1 / 30,
        human_delay=0.25, human_gain=[[100.0], [1000.0]], c_tau=0.6),
    "no servo delay, delay of one frame": dict(
        k_d=[0.1, 0.25], initial_error=[1e-4, -1e-4], duration=1.0, servo_delay=0.0,
        human_delay=10 * _T),
    "two diverge at different frames": dict(
        k_d=[0.4, 0.6, 0.9], initial_error=1e-4, duration=3.0, divergence_bound=3e-4,
        servo_delay=3 * _T, human_gain=3000.0),
    "all diverge (early stop)": dict(
        k_d=[0.6, 0.9], initial_error=1e-4, duration=3.0, divergence_bound=3e-4,
        servo_delay=3 * _T, human_gain=3000.0),
    "end point reached": dict(k_d=0.08, initial_error=[1e-3, -1e-3],
                              c=[0.004, 0.008], path=LinePath(length=0.01)),
    "stride of two frames": dict(k_d=0.1, initial_error=1e-4, duration=0.5,
                                 record_stride=20),
}


@pytest.mark.parametrize("name", list(_CASES))
def test_line_loop_is_bitwise_the_generic_loop(monkeypatch, name, count_calls, assert_same_run):
    calls = count_calls(_sim, "_run_line_true")
    fast = simulate("path", "human", canonical=True, progress=False, **_CASES[name])
    monkeypatch.setattr(_sim, "_FAST_LINE", False)
    # the reference is the numpy tick loop (also for one member, which
    # would otherwise run on floats: models.simulate.linescalar)
    monkeypatch.setattr(_core, "_SCALAR_LINE", False)
    ref = simulate("path", "human", canonical=True, progress=False, **_CASES[name])
    assert calls == [1]  # the frame loop ran, the reference did not
    assert_same_run(fast, ref)
    # the case's scenario happened
    if name.startswith("two diverge"):
        assert list(ref.diverged) == [False, True, True]
        assert ref.divergence_time[1] != ref.divergence_time[2]
    if name.startswith("all diverge"):
        assert ref.diverged.all() and ref.options["n_ticks"] < 900
    if name == "end point reached":
        assert np.all(ref.metrics["completed"])


@pytest.mark.parametrize("kw", [
    dict(canonical=True, human_delay=3 * _T),                 # delay under a frame
    dict(canonical=True, path="sine"),                        # a curved path
    dict(canonical=True, sensor_noise=1e-6),
    dict(canonical=True, human=HumanModel.canonical().with_arm()),
    dict(canonical=True, velocity_lag=0.01),
    dict(canonical=True, force_filter_hz=5.0),
    dict(canonical=True, record_stride=3),
])
def test_other_configurations_take_the_generic_loop(monkeypatch, kw):
    calls = []
    monkeypatch.setattr(_sim, "_run_line_true", lambda *a, **k: calls.append(1))
    r = simulate("path", "human", progress=False, duration=0.2, **kw)
    assert calls == [] and r.errors.shape[0] > 1


#: One member on the straight path through models.simulate.linescalar (the
#: tick loop on floats): the arm at the tick-rate camera (tests/test_robust.py),
#: divergence, the end point, no servo delay, frames of 10 ticks with a human
#: delay below a frame (the frame loop's condition fails), a record stride,
#: an error scale
_SCALAR_CASES = {
    "arm, tick-rate camera": dict(
        human=HumanModel.canonical().with_arm(0.5, 2.0, 100.0), k_d=0.3,
        initial_error=1e-4, duration=1.0, divergence_bound=1.0,
        sensor_period=_T, sensor_latency=_T),
    "arm diverges": dict(human=HumanModel.canonical().with_arm(), c=0.01, k_d=0.5,
                         initial_error=1e-3, duration=1.0, divergence_bound=5e-3),
    "end point, no servo delay": dict(
        human=HumanModel.canonical().with_arm(0.3, 10.0, 200.0), k_d=0.2,
        initial_error=-3e-4, servo_delay=0.0, path=LinePath(length=0.01),
        sensor_period=_T, sensor_latency=_T),
    "frames of 10, short human delay, stride, error scale": dict(
        k_d=0.6, initial_error=2e-3, duration=1.0, human_delay=3 * _T,
        servo_delay=3 * _T, record_stride=3, error_scale=2.0),
    # models.operators: the tick-timing arm schedule, the servo-timing arm
    # with the command a tick old, impedances without servo delay (the hand
    # velocity solved every tick), one of them past kd_max (grows and is
    # stopped), a schedule of three servo delays
    "operator: tick-timing arm schedule": dict(
        operator=ArmSchedule(np.linspace(0.2, 1.5, 40), 6.45, np.linspace(50.0, 300.0, 40)),
        k_d=0.5, initial_error=1e-4, duration=1.0, divergence_bound=1.0, record_stride=1,
        sensor_period=_T, sensor_latency=_T, human_delay=2 * _T),
    "operator: servo-timing arm, a tick of servo delay": dict(
        operator=ArmSchedule(1.0, 50.0, 100.0, timing="servo"), k_d=0.65,
        initial_error=1e-4, duration=1.0, divergence_bound=1.0),
    "operator: impedance, no servo delay": dict(
        operator=Impedance.from_branches([("mass", 1.0), ("damper", 50.0),
                                          ("spring", 100.0)], _T),
        k_d=0.3, initial_error=1e-6, duration=1.0, divergence_bound=1.0, record_stride=1,
        servo_delay=0.0, human_gain=0.0, human_delay=0.0, sensor_period=_T,
        sensor_latency=0.0),
    "operator: damper past kd_max, no servo delay, stopped": dict(
        operator=Impedance.from_branches([("damper", 20.0)], _T), k_d=0.95,
        initial_error=1e-6, duration=1.0, divergence_bound=3e-6, servo_delay=0.0,
        human_gain=0.0, human_delay=0.0, sensor_period=_T, sensor_latency=0.0),
    "operator: mass, three ticks of servo delay": dict(
        operator=Impedance.from_branches([("mass", 1.5)], _T), k_d=0.3,
        initial_error=1e-4, duration=1.0, divergence_bound=1.0, servo_delay=3 * _T),
    # models.controller: the force filter and the virtual mass, with the
    # arm at the tick-rate camera, without servo delay (with an impedance:
    # the hand velocity solved through the filter and the mass), and
    # diverging
    "controller: filter and mass, arm, tick-rate camera": dict(
        human=HumanModel.canonical().with_arm(0.5, 2.0, 100.0), k_d=0.4,
        force_filter_hz=5.0, virtual_mass=2.0, initial_error=1e-4, duration=1.0,
        divergence_bound=1.0, sensor_period=_T, sensor_latency=_T, human_delay=2 * _T),
    "controller: virtual mass, no servo delay": dict(
        virtual_mass=0.3, k_d=0.4, initial_error=1e-4, duration=1.0, servo_delay=0.0,
        c_tau=0.9),
    "controller and operator: filter and mass, impedance, no servo delay": dict(
        operator=Impedance.from_branches([("mass", 1.0), ("damper", 50.0),
                                          ("spring", 100.0)], _T),
        force_filter_hz=10.0, virtual_mass=0.5, k_d=0.7, initial_error=1e-4,
        duration=1.0, divergence_bound=1.0, record_stride=1, servo_delay=0.0),
    "controller: filter, diverges": dict(
        force_filter_hz=30.0, k_d=0.9, human_gain=3000.0, initial_error=1e-4,
        duration=3.0, divergence_bound=3e-4, servo_delay=3 * _T),
}


@pytest.mark.parametrize("name", list(_SCALAR_CASES))
def test_one_member_float_loop_is_bitwise_the_numpy_loop(monkeypatch, name, count_calls,
                                                         assert_same_run):
    # reference: the numpy tick loop (models.simulate.core._run_path) on the
    # same one-member run
    ls = importlib.import_module("models.simulate.linescalar")
    calls = count_calls(ls, "_run_line_scalar")
    kw = _CASES.get(name, _SCALAR_CASES[name])
    fast = simulate("path", "human", canonical=True, progress=False, **kw)
    monkeypatch.setattr(_core, "_SCALAR_LINE", False)
    ref = simulate("path", "human", canonical=True, progress=False, **kw)
    assert calls == [1]  # the float loop ran, the reference did not
    assert_same_run(fast, ref)
    if name.endswith(("stopped", "diverges")):  # the case's scenario happened
        assert ref.diverged.all() and ref.options["n_ticks"] < 300 * kw["duration"]


def test_one_member_float_hand_velocity_is_the_numpy_solve():
    # reference: models.simulate.core._solve_hand_velocity on arrays of one
    # member with the law of the line's direction; random forces, errors,
    # ports (z0 < 0: a non-passive port, g decreasing, so that the bracket
    # and bisection steps are taken) and scales, including solves that do
    # not converge (both raise)
    from models.fixture import _frame_terms, _velocity_single

    ls = importlib.import_module("models.simulate.linescalar")
    rng = np.random.default_rng(7)
    D, nrm = np.array([[1.0], [0.0]]), np.array([[-0.0], [1.0]])
    raised = 0
    for _ in range(100):
        c, ct, kd = rng.uniform(1e-3, 1e-2), rng.uniform(0, 1), rng.uniform(0, 0.99)
        u = np.array([[0.0], [rng.normal() * 10.0 ** rng.uniform(-6, 0)]])
        f = rng.normal(size=(2, 1)) * 10.0 ** rng.uniform(-2, 2)
        z0 = rng.choice([1.0, -1.0, 1.0]) * 10.0 ** rng.uniform(-1, 5)
        s = rng.normal() * 10.0 ** rng.uniform(-3, 3)
        terms = _frame_terms(D, u, np.array([kd]))
        tf = (1.0, 0.0, float(terms[1][0, 0]), float(terms[1][1, 0]), 1.0 - kd,
              float(terms[3][0]))
        got = ref = None
        with np.errstate(all="ignore"):
            try:
                ref = float(_core._solve_hand_velocity(
                    lambda fx: _velocity_single(fx, D, np.array([c]), np.array([ct]),
                                                np.array([kd]), terms),
                    f, nrm, np.array([z0]), np.array([s]), np.array([c * ct]))[0])
            except RuntimeError:
                pass
            try:
                got = ls._hand_velocity(float(f[0, 0]), float(f[1, 0]), z0, s, c * ct,
                                        lambda f0, f1: ls._law(f0, f1, tf, c, ct, kd))
            except RuntimeError:
                pass
        if ref is None:
            assert got is None
            raised += 1
            continue
        assert got == ref and np.signbit(got) == np.signbit(ref), (f, z0, s, got, ref)
    assert 0 < raised < 30


def test_one_member_float_law_is_velocity_single():
    # reference: models.fixture._velocity_single with _frame_terms on arrays
    # of one member, at random and degenerate inputs (D_g below its zero
    # test: f normal to D and u = 0; zero force; a zero direction; NaN, inf)
    from models.fixture import _frame_terms, _velocity_single

    ls = importlib.import_module("models.simulate.linescalar")
    rng = np.random.default_rng(31)
    cases = [(rng.normal(size=2) * 10.0 ** rng.uniform(-3, 3), rng.normal(size=2),
              rng.normal(size=2) * 10.0 ** rng.uniform(-8, 0)) for _ in range(200)]
    cases += [((0.0, 2.0), (1.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), (1.0, 0.0), (0.0, 1e-4)),
              ((1.0, 2.0), (0.0, 0.0), (1e-4, 0.0)), ((np.nan, 1.0), (1.0, 0.0), (0.0, 1e-4)),
              ((np.inf, 1.0), (1.0, 0.0), (0.0, 1e-4)), ((-0.0, 3.0), (-0.0, 1.0), (-0.0, 0.0)),
              ((0.0, 2.0), (1.0, 0.0), (0.0, 1e-300)),  # tiny D_g: zeroed
              ((1.0, 2.0), (1.0, 0.0), (0.0, np.nan)),  # np.maximum's NaN
              ((1.0, 2.0), (1.0, np.nan), (0.0, 1e-4))]
    for f, D, u in cases:
        c, ct, kd = rng.uniform(0.001, 5), rng.uniform(0, 1), rng.uniform(0, 0.99)
        Da, ua, fa = (np.array(x, dtype=float).reshape(2, 1) for x in (D, u, f))
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            t = _frame_terms(Da, ua, np.array([kd]))
            ref = _velocity_single(fa, Da, np.array([c]), np.array([ct]), np.array([kd]), t)
            du0, du1 = ls._unit2(float(D[0]), float(D[1]))
            tf = (du0, du1, float(t[1][0, 0]), float(t[1][1, 0]), 1.0 - kd, float(t[3][0]))
            out = ls._law(float(f[0]), float(f[1]), tf, c, ct, kd)
        assert (du0, du1) == (float(t[0][0, 0]), float(t[0][1, 0])) or np.isnan(du0)
        np.testing.assert_array_equal(np.array(out), ref[:, 0], err_msg=str((f, D, u)))
        assert np.array_equal(np.signbit(np.array(out)), np.signbit(ref[:, 0])), (f, D, u)
