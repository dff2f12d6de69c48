"""The cone's lean canonical tick loop (models/simulate/cone.py) against the
generic tick loop it replaces (models/simulate/rcmloop.py ``_run_rcm``,
selected with ``models.simulate.run._FAST_CONE = False``): the same model
with the 3x3 products written out, so the two agree to rounding.

References: the generic loop (the reference implementation of the model)
on the paper's cone trials (both users, the paper's designs) to 1e-12 in
every state, error, force, azimuth and tool axis; on an unstable bracket of
gains, where rounding grows with the run, to 1e-12 of each member's own
growth; divergence times, revolution stops and tick counts identical.
"""

import importlib
import math

import numpy as np
import pytest

from models.params import paper_design
from models.simulate import simulate
from models.users import HumanModel

_sim = importlib.import_module("models.simulate.run")


def _both(monkeypatch, count_calls, **kw):
    calls = count_calls(_sim, "_run_rcm_canonical")
    fast = simulate("rcm", progress=False, **kw)
    monkeypatch.setattr(_sim, "_FAST_CONE", False)
    ref = simulate("rcm", progress=False, **kw)
    monkeypatch.setattr(_sim, "_FAST_CONE", True)
    return fast, ref, calls


_ATTRS = ("states", "tool", "forces", "errors", "along")


@pytest.mark.parametrize("user, kw", [
    ("perfect", dict(initial_error=[0.05, -0.02, 1e-3], revolutions=0.25)),
    ("human", dict(initial_error=[0.01, -0.01], duration=1.5)),
    ("human", dict(initial_error=0.01, duration=1.0, human_delay=0.0, servo_delay=0.0,
                   human_gain=[50.0, 200.0])),
])
def test_paper_trials_agree_with_the_generic_loop(monkeypatch, user, kw, count_calls):
    fast, ref, calls = _both(monkeypatch, count_calls, user=user, canonical=True, **kw)
    assert calls == [1]  # the lean loop ran, the reference did not
    assert fast.options["n_ticks"] == ref.options["n_ticks"]
    np.testing.assert_array_equal(fast.time, ref.time)
    for attr in _ATTRS:
        a, b = getattr(fast, attr), getattr(ref, attr)
        assert a.shape == b.shape, attr
        assert np.max(np.abs(a - b)) <= 1e-12, attr
    np.testing.assert_array_equal(fast.diverged, ref.diverged)
    np.testing.assert_array_equal(fast.divergence_time, ref.divergence_time)
    for key in ref.metrics:
        np.testing.assert_allclose(fast.metrics[key], ref.metrics[key], rtol=1e-9,
                                   atol=1e-12, err_msg=key)


def test_unstable_bracket_agrees_to_its_growth(monkeypatch, count_calls):
    # a validation round: gains across the boundary (k_d* = 0.6997 with three
    # ticks of servo delay and the error in degrees); rounding differences
    # grow with each member's own growth factor
    kd = np.linspace(0.6, 0.8, 12)
    e0 = 1e-7
    fast, ref, calls = _both(monkeypatch, count_calls, user="perfect", canonical=True, k_d=kd,
                             initial_error=e0, duration=1.0,
                             servo_delay=3 * paper_design("rcm", "perfect")["servo_period"],
                             error_scale=180 / math.pi)
    assert calls == [1]
    growth = np.max(np.abs(ref.errors), axis=0) / e0
    assert np.max(growth) > 10 and np.min(growth) < 1  # both sides of the boundary
    err = np.max(np.abs(fast.errors - ref.errors), axis=0)
    assert np.all(err <= 1e-12 * np.maximum(growth, 1.0))


def test_divergence_and_revolution_stops_are_the_generic_loops(monkeypatch, count_calls):
    # one member diverges (k_d past the boundary 0.6997, a small bound), two
    # finish their quarter revolution
    fast, ref, calls = _both(monkeypatch, count_calls, user="perfect", canonical=True,
                             k_d=[0.3, 0.9, 0.1], initial_error=[0.002, 1e-3, -0.002],
                             revolutions=0.25, divergence_bound=0.004,
                             servo_delay=3 * paper_design("rcm", "perfect")["servo_period"],
                             error_scale=180 / math.pi)
    assert calls == [1]
    assert bool(ref.diverged[1]) and not ref.diverged[0]
    np.testing.assert_array_equal(fast.diverged, ref.diverged)
    np.testing.assert_array_equal(fast.divergence_time, ref.divergence_time)
    np.testing.assert_array_equal(fast.metrics["execution_time"],
                                  ref.metrics["execution_time"])
    assert fast.options["n_ticks"] == ref.options["n_ticks"]
    assert np.max(np.abs(fast.states - ref.states)) <= 1e-12


@pytest.mark.parametrize("kw", [
    dict(user="perfect"),                                      # joint-space hold
    dict(user="perfect", canonical=True, sensor_noise=1e-6),
    dict(user="perfect", canonical=True, record_stride=2),
    dict(user="perfect", canonical=True, velocity_lag=0.01),
    dict(user="human", canonical=True, human=HumanModel(sees="display", tremor=0.0,
                                                        push_variation=0.0,
                                                        force_noise=0.0)),
    dict(user="human", canonical=True, force_filter_hz=5.0),
])
def test_other_configurations_take_the_generic_loop(monkeypatch, kw):
    calls = []
    monkeypatch.setattr(_sim, "_run_rcm_canonical", lambda *a, **k: calls.append(1))
    r = simulate("rcm", progress=False, duration=0.05, **kw)
    assert calls == [] and r.errors.shape[0] > 1


def test_generic_loop_rotation_matrices_are_euler_xyz_matrix_bitwise():
    """The twist-hold step of the generic loop builds ``R = Rx Ry Rz`` in
    place (``rcmloop._euler_matrix``); reference: ``models.tasks.euler_xyz_matrix``
    (stacked rows), the same elements, signed zeros, layout and products, so
    equal bit for bit, including angles 0, -0 and multiples of pi/2."""
    from models.tasks import euler_xyz_matrix

    rcmloop = importlib.import_module("models.simulate.rcmloop")
    rng = np.random.default_rng(3)
    for B in (1, 3, 24):
        for scale in (1e-9, 0.1, 1.0, 4.0):
            t = [scale * rng.standard_normal(B) for _ in range(3)]
            t[0][0], t[1][-1], t[2][0] = -0.0, math.pi / 2, 0.0
            a, b = rcmloop._euler_matrix(*t), euler_xyz_matrix(*t)
            assert a.shape == b.shape == (B, 3, 3) and a.strides == b.strides
            assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))


def test_generic_loop_cone_law_is_bitwise_velocity_single(count_calls):
    # reference: models.fixture._velocity_single with the cone's terms (what
    # the generic loop called before conetick._ConeLaw), on random 3-vector
    # forces and errors; degenerate ticks must go through it
    from models.controller import _dg_unit
    from models.fixture import _frame_terms, _unit_c, _velocity_single

    ct_mod = importlib.import_module("models.simulate.conetick")
    fallbacks = count_calls(ct_mod, "_velocity_single", _velocity_single)
    rng = np.random.default_rng(23)
    B = 12
    c, ct, kd = rng.uniform(0.1, 5, B), rng.uniform(0, 1, B), rng.uniform(0, 0.99, B)
    D = np.zeros((3, B))
    D[2] = 1.0
    du0 = _unit_c(D)
    law = ct_mod._ConeLaw(du0, c, ct, kd)
    for case, fallback in (("regular", False), ("zero force", True), ("nan", True),
                           ("inf", True), ("D_g below its guard", True), ("B = 1", False)):
        fallbacks.clear()
        f = rng.normal(size=(3, B)) * 10 ** rng.uniform(-3, 3, B)
        u = rng.normal(size=(3, B)) * 10 ** rng.uniform(-6, 0, B)
        if case == "zero force":
            f[:, 5] = 0.0
        elif case == "nan":
            f[0, 4] = np.nan
        elif case == "inf":
            f[1, 9] = np.inf
        elif case == "D_g below its guard":  # f normal to the axis, u ~ 0
            f[2, 3], u[:, 3] = 0.0, 1e-20
        d, lw = du0, law
        if case == "B = 1":
            f, u, d = f[:, :1], u[:, :1], du0[:, :1].copy()
            lw = ct_mod._ConeLaw(d, c[:1], ct[:1], kd[:1])
        terms = _frame_terms(D[:, :d.shape[1]], u, kd[:d.shape[1]])
        terms = (d,) + terms[1:]
        with np.errstate(invalid="ignore", over="ignore"):
            ref = _velocity_single(f, D[:, :d.shape[1]], c[:d.shape[1]], ct[:d.shape[1]],
                                   kd[:d.shape[1]], terms)
            out = lw(f, terms)
            # the unit D_g the virtual mass reads (models.controller._dg_unit)
            gref = _dg_unit(f, D[:, :d.shape[1]], kd[:d.shape[1]], terms)
            g = lw.dg_unit(f, terms)
        np.testing.assert_array_equal(out, ref, err_msg=case)
        np.testing.assert_array_equal(g, gref, err_msg=case)
        assert fallbacks == ([1] if fallback else []), case
    # the law's own D_g only for the forces and terms of its last call
    f2 = f + rng.normal(size=f.shape)
    np.testing.assert_array_equal(lw.dg_unit(f2, terms), _dg_unit(f2, d, kd[:1], terms))


def test_generic_loop_cone_geometry_is_bitwise_the_task_functions():
    # references: models.tasks.tool_axis, RcmCone.cone_error / error_vector
    # and euler_xyz_rates, and the loop's azimuthal vector and unwrap,
    # at angles including the cone axis (|z_xy| = 0) and signed zeros
    from models.tasks import RcmCone, euler_xyz_rates, tool_axis

    ct_mod = importlib.import_module("models.simulate.conetick")
    rng = np.random.default_rng(4)
    cone = RcmCone()
    B = 9
    geo = ct_mod._ConeGeometry(cone, B)
    for case in ("random", "on the axis", "signed zeros", "signed zeros off the axis"):
        t1, t2 = rng.uniform(-1.5, 1.5, B), rng.uniform(-1.5, 1.5, B)
        if case == "on the axis":
            t1[2], t2[2] = 0.0, 0.0
        elif case == "signed zeros":
            t1[:3], t2[:3] = -0.0, (0.0, -0.0, 0.3)
        elif case == "signed zeros off the axis":
            t1[:3], t2[:3] = (-0.0, 0.0, -0.0), 0.3
        zx, zy, zz, e, rho, okr, ephi = geo.tick(t1, t2)
        ref = tool_axis(t1, t2)
        for a, b in zip((zx, zy, zz), ref):
            np.testing.assert_array_equal(a, b, err_msg=case)
            assert np.array_equal(np.signbit(a), np.signbit(b)), case
        np.testing.assert_array_equal(e, cone.cone_error(*ref), err_msg=case)
        r = np.hypot(ref[0], ref[1])
        ok = r > 0
        ep = np.zeros((3, B))
        ep[0] = np.where(ok, -ref[1] / np.where(ok, r, 1.0), 0.0)
        ep[1] = np.where(ok, ref[0] / np.where(ok, r, 1.0), 1.0)
        np.testing.assert_array_equal(ephi, ep, err_msg=case)
        assert np.array_equal(np.signbit(ephi), np.signbit(ep)), case
        out = geo.error_vector(zx, zy, zz, rho, okr, ephi, np.empty((3, B)))
        np.testing.assert_array_equal(out, np.array(cone.error_vector(*ref)), err_msg=case)
        w = rng.normal(size=(3, B))
        for a, b in zip(geo.rates(*w), euler_xyz_rates(t1, t2, *w)):
            np.testing.assert_array_equal(a, b, err_msg=case)
        az, az0 = rng.uniform(-4, 4, B), rng.uniform(-4, 4, B)
        np.testing.assert_array_equal(geo.unwrap(az, az0),
                                      (az - az0 + math.pi) % (2 * math.pi) - math.pi)


#: One member with the joint hold through models.simulate.conescalar (the
#: tick loop on floats): the paper's four runs (short), a divergence, the
#: true error seen with a servo delay, frames of 4 ticks with a latency of
#: two and a record stride
_T = 1 / 300
_SCALAR_CASES = {
    "perfect, closed loop": dict(user="perfect", revolutions=0.3, initial_error=0.035),
    "documented operator": dict(user="human", revolutions=0.3, seed=3),
    "open loop operator": dict(user="human", k_d=0.0, revolutions=0.2),
    "divergence": dict(user="perfect", k_d=0.9, initial_error=1e-3, revolutions=0.5,
                       divergence_bound=0.004, servo_delay=3 * _T,
                       error_scale=180 / math.pi),
    "true error, servo delay": dict(user="human", human=HumanModel(sees="true"),
                                    k_d=0.2, servo_delay=3 * _T, duration=1.0),
    "frames of 4, stride": dict(user="human", sensor_period=4 * _T,
                                sensor_latency=8 * _T, human_delay=10 * _T,
                                record_stride=3, duration=1.0),
}


@pytest.mark.parametrize("name", list(_SCALAR_CASES))
def test_one_member_float_loop_is_bitwise_the_numpy_loop(monkeypatch, name, count_calls,
                                                         assert_same_run):
    # reference: the numpy tick loop (models.simulate.rcmloop._run_rcm)
    rcmloop = importlib.import_module("models.simulate.rcmloop")
    cs = importlib.import_module("models.simulate.conescalar")
    calls = count_calls(cs, "_run_rcm_scalar")
    kw = dict(_SCALAR_CASES[name])
    user = kw.pop("user")
    fast = simulate("rcm", user, progress=False, **kw)
    monkeypatch.setattr(rcmloop, "_SCALAR_CONE", False)
    ref = simulate("rcm", user, progress=False, **kw)
    assert calls == [1]  # the float loop ran, the reference did not
    assert_same_run(fast, ref)
    if name == "divergence":
        assert bool(ref.diverged[0] if np.ndim(ref.diverged) else ref.diverged)


def test_one_member_float_cone_law_is_velocity_single():
    # reference: models.fixture._velocity_single with the cone's terms on
    # arrays of one member, at random and degenerate inputs
    from models.fixture import _frame_terms, _unit_c, _velocity_single

    cs = importlib.import_module("models.simulate.conescalar")
    rng = np.random.default_rng(41)
    D = np.zeros((3, 1))
    D[2] = 1.0
    du = _unit_c(D)
    cases = [(rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3),
              rng.normal(size=3) * 10.0 ** rng.uniform(-8, 0)) for _ in range(200)]
    cases += [((1.0, 2.0, 0.0), (0.0, 1e-300, 0.0)),   # tiny D_g: zeroed
              ((0.0, 0.0, 0.0), (1e-3, 0.0, 0.0)), ((np.nan, 1.0, 1.0), (1e-3, 0.0, 0.0)),
              ((1.0, np.inf, 1.0), (1e-3, 0.0, 0.0)), ((-0.0, -0.0, 2.0), (-0.0, 0.0, -0.0)),
              ((1.0, 2.0, 3.0), (0.0, np.nan, 0.0))]
    for f, u in cases:
        c, ct, kd = rng.uniform(0.001, 5), rng.uniform(0, 1), rng.uniform(0, 0.99)
        fa, ua = (np.array(x, dtype=float).reshape(3, 1) for x in (f, u))
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            t = _frame_terms(D, ua, np.array([kd]))
            ref = _velocity_single(fa, D, np.array([c]), np.array([ct]), np.array([kd]),
                                   (du,) + t[1:])
            tf = tuple(float(x) for x in t[1][:, 0]) + (1.0 - kd, float(t[3][0]))
            dot = cs._dot_ez(*(float(x) for x in u))
            out = cs._law(tuple(float(x) for x in f), tf, c, ct, kd)
        # _frame_terms' <D> u is u - e_z (e_z . u) with the exact dot product
        np.testing.assert_array_equal(np.array([u[0] - 0.0 * dot, u[1] - 0.0 * dot,
                                                u[2] - 1.0 * dot]), t[1][:, 0])
        np.testing.assert_array_equal(np.array(out), ref[:, 0], err_msg=str((f, u)))
        assert np.array_equal(np.signbit(np.array(out)), np.signbit(ref[:, 0])), (f, u)
