"""Tests of the generic derivation (symbolic/fixture_derive.py, issue 14
stage 2).

References: the paper's two tasks' derivation in symbolic/derive.py (written
per task, independently of the fixture interface): beta_m, beta_h, beta_e
and the cone's kappa(A) to 1e-12; the circle's factor against the closed
form kappa(A) = (sin((A+1) alpha) - sin(A alpha)) / alpha with
alpha = c F T / R (the cone's form with the circle's turn per tick); the
plane's, point's and sphere's B matrices against the line's scalar (m
decoupled copies); a helix tube's frame coupling B_e against a central
finite difference of the numeric closest-point error along the reference
motion (Newton on the lambdified geometry, an independent path).
"""

import numpy as np
import pytest
import sympy as sp

from models.fixtures import Circle, Cone, Line, Plane, Point, SinePath, Sphere, Tube
from symbolic import derive
from symbolic.fixture_derive import (
    decoupled_coefficients,
    fixture_linearise,
    fixture_rate,
    fixture_rotation_factor,
)

_PTS = [(0.004, 0.3, 0.055, 2.0, 22360.68, 0.0), (5.0, 0.0, 0.5, 0.2, 1.0, 0.0),
        (0.01, 0.7, 0.3, 1.3, 57.0, 40.0)]


def _ref(task, user):
    lin = derive.linearise(task, user)
    geo = {derive.gamma: Cone().half_angle, derive.phi: 0.4, derive.psi: 0.7}
    args = (derive.c, derive.c_tau, derive.k_d, derive.F, derive.s, derive.K_h)
    return sp.lambdify(args, [b.subs(geo) for b in (lin.beta_e, lin.beta_m, lin.beta_h)])


@pytest.mark.parametrize("fixture, task", [(SinePath(), "path"), (Line(), "path"),
                                           (Cone(), "rcm")])
@pytest.mark.slow
@pytest.mark.parametrize("user", ["perfect", "human"])
def test_paper_tasks_static_coefficients(fixture, task, user):
    gen, _ = decoupled_coefficients(fixture, user)
    ref = _ref(task, user)
    for pt in _PTS:
        want = [float(v) for v in ref(*pt)]
        got = [float(v) for v in gen(*pt)]
        assert got == pytest.approx(want, rel=1e-12, abs=1e-300)


@pytest.mark.slow
@pytest.mark.parametrize("user", ["perfect", "human"])
def test_cone_rotation_factor_is_kappa(user):
    ref = derive.numeric_rotation_factor("rcm", user)
    ages = np.arange(0, 40.0)
    for term in ("m", "h") if user == "human" else ("m",):
        k = fixture_rotation_factor(Cone(), user, term)
        for pt in _PTS[1:]:
            if term == "h" and pt[1] == 0:   # no human term at c_tau = 0: factor 1
                assert np.all(k(*pt, 1 / 300, ages) == 1.0)
                continue
            got = k(*pt, 1 / 300, ages)
            want = ref(*pt, 1 / 300, ages)
            assert np.allclose(got, want, rtol=1e-12, atol=0)
            assert np.ptp(got) > 1e-7          # it does turn


def test_circle_rotation_factor_closed_form():
    R = 0.02
    k = fixture_rotation_factor(Circle(radius=R), "perfect")
    A = np.arange(0, 30.0)
    c, F, T = 0.004, 2.0, 1 / 300
    alpha = c * F * T / R
    want = (np.sin((A + 1) * alpha) - np.sin(A * alpha)) / alpha
    assert np.allclose(k(c, 0.3, 0.055, F, 22360.68, 0.0, T, A), want, rtol=1e-12, atol=0)
    assert fixture_rotation_factor(Line(), "human") is None   # straight: identically 1


@pytest.mark.parametrize("fixture", [Plane(normal=(0.0, 0.6, 0.8)), Point((0.0, 0.01, 0.0)),
                                     Sphere(radius=0.05)])
def test_decoupled_copies_of_the_line(fixture):
    lin = fixture_linearise(fixture, "human")
    line = _ref("path", "human")
    args = (derive.c, derive.c_tau, derive.k_d, derive.F, derive.s, derive.K_h)
    for pt in _PTS:
        be, bm, bh = (np.asarray(sp.lambdify(args, M)(*pt), dtype=float).reshape(fixture.m,
                                                                                   fixture.m)
                      for M in (lin.B_e, lin.B_m, lin.B_h))
        _, rbm, rbh = (float(v) for v in line(*pt))
        eye = np.eye(fixture.m)
        assert np.allclose(be, 0, atol=1e-15)
        assert np.allclose(bm, rbm * eye, rtol=1e-12, atol=1e-15 * abs(rbm))
        assert np.allclose(bh, rbh * eye, rtol=1e-12, atol=1e-15 * abs(rbh))


@pytest.mark.slow
def test_helix_tube_frame_coupling_against_finite_differences():
    s = sp.Symbol("s")
    tube = Tube([0.02 * sp.cos(s), 0.02 * sp.sin(s), 0.01 * s], s, (0.0, 6.0))
    sig = 0.3
    lin = fixture_linearise(tube, "perfect", sigma=sig)
    c, ct, kd, F, sc = 0.004, 0.3, 0.055, 2.0, 1.0
    args = (derive.c, derive.c_tau, derive.k_d, derive.F, derive.s, derive.K_h)
    Be = np.asarray(sp.lambdify(args, lin.B_e)(c, ct, kd, F, sc, 0.0), dtype=float)
    assert abs(Be[1, 0]) > 1e-3 and abs(Be[1, 0] + Be[0, 1]) < 1e-12  # a turning frame
    # numeric: the tool at r(sig) + N e moving with the reference velocity
    # v = c F t(sig) (the law's output at e_m = 0); de/dt by central differences
    base = tube.closest(np.asarray(tube.numeric()["point"]([0] * 3, [0, 0, 1], [sig]),
                                   dtype=float).ravel(), guess=[sig])
    v = c * F * base.push[:3]
    h = 1e-4
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-6
        p0 = base.point + base.N[:3] @ e
        ep = tube.closest(p0 + h * v, guess=[sig]).error
        em = tube.closest(p0 - h * v, guess=[sig]).error
        rate = (ep - em) / (2 * h)
        assert np.allclose(rate, Be[:, j] * 1e-6, rtol=1e-4, atol=1e-12)  # O(e kappa)


def test_rate_rejects_non_uniform_motion():
    with pytest.raises(ValueError, match="not a uniform"):
        fixture_rate(SinePath(), "perfect", moving=True)
    with pytest.raises(ValueError, match="user="):
        fixture_rate(Line(), "robot")


# ------------------------------------------------------------------ plants
_TIMINGS = [dict(servo_period=1 / 300),
            dict(servo_period=1 / 300, servo_delay=1 / 300, sensor_period=1 / 30,
                 sensor_latency=1 / 30)]


@pytest.mark.parametrize("timing", _TIMINGS)
@pytest.mark.parametrize("user", ["perfect", "human"])
@pytest.mark.parametrize("fixture, task", [(SinePath(), "path"), (Cone(), "rcm"),
                                           (Point((0.0, 0.0, 0.01)), "path"),
                                           (Plane(normal=(0.0, 0.6, 0.8)), "path")])
def test_plants_through_the_generic_path(fixture, task, user, timing):
    """The paper's two through the generic derivation reproduce
    plant_arrays(task) (the per-task derivation) to 1e-12; the point and the
    plane give the line's plant (decoupled copies)."""
    from models.params import paper_design
    from symbolic.fixture_plants import fixture_plant_arrays
    from symbolic.plants import plant_arrays

    kw = {k: v for k, v in paper_design(task, user).items()
          if k in ("c", "c_tau", "force", "error_scale", "human_gain")}
    kw["k_d"] = np.array([0.02, 0.08, 0.3])
    extra = dict(human_delay=timing["servo_period"] * 3) if user == "human" else {}
    if user != "human":
        kw["human_gain"] = 0.0
    for kind in ("closed", "loop"):
        ref = plant_arrays(task, user, kind=kind, **kw, **timing, **extra)
        got = fixture_plant_arrays(fixture, user, kind=kind, **kw, **timing, **extra)
        for name in ("A", "B", "C", "D"):
            a, b = getattr(got, name), getattr(ref, name)
            assert a.shape == b.shape
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()))
        assert got.state_names == ref.state_names and got.dt == ref.dt


@pytest.mark.slow
def test_coupled_fixture_is_refused():
    from symbolic.fixture_plants import fixture_plant_arrays

    s = sp.Symbol("s")
    tube = Tube([0.02 * sp.cos(s), 0.02 * sp.sin(s), 0.01 * s], s, (0.3, 6.0))
    with pytest.raises(ValueError, match="couples the error components.*fixture_mimo_arrays"):
        fixture_plant_arrays(tube, "perfect", c=0.004, c_tau=0.3, k_d=0.1, force=2.0,
                             servo_period=1 / 300)


@pytest.mark.parametrize("fixture, task, user", [
    (Point((0.0, 0.0, 0.01)), "path", "perfect"),
    (SinePath(), "path", "human"),
    (Cone(), "rcm", "perfect"),
])
def test_fixture_stable_sets_match_the_paper_analysis(fixture, task, user):
    """The exact k_d set through the generic path and loop_gain_intervals
    against analysis.stable_kd_intervals (the per-task polynomial route)."""
    from analysis import stable_kd_intervals
    from analysis.fixture_stability import fixture_stable_kd_intervals
    from models.params import paper_design

    kw = paper_design(task, user)
    kw.pop("k_d")
    if user == "perfect":
        kw.pop("human_gain")
        kw.pop("human_delay")
    ref = stable_kd_intervals(task, user, **kw)
    got = fixture_stable_kd_intervals(fixture, user, **kw)
    assert len(got.intervals) == len(ref.intervals) >= 1
    for (a, b), (c, d) in zip(got.intervals, ref.intervals):
        assert a == pytest.approx(c, rel=1e-9, abs=1e-12)
        assert b == pytest.approx(d, rel=1e-9, abs=1e-12)


def test_shared_xreplace_is_sympys_xreplace():
    """symbolic.fixture_derive._xreplace (each distinct subexpression
    replaced once) against sympy's own ``xreplace`` (reference): equal
    results on an expression with a subexpression shared 2**12 times as a
    tree, a rule that replaces a compound node, a rule that matches nothing
    (the very objects back), an empty rule, a matrix, the tube's moving rate."""
    from symbolic.fixture_derive import _sigma, _xreplace, fixture_rate

    x, y, z = sp.symbols("x y z", real=True)
    e = sp.sin(x) * y + sp.exp(x * y)
    for _ in range(12):  # a DAG of 13 levels: 2**12 copies of e as a tree
        e = sp.cos(e) + e * z
    for rule in ({x: 2 * z}, {x * y: sp.pi}, {sp.sin(x): y ** 2, z: 1},
                 {sp.Symbol("unused"): 1}):
        assert _xreplace(e, rule) == e.xreplace(rule)
    assert _xreplace(e, {sp.Symbol("unused"): 1}) is e and _xreplace(e, {}) is e
    M = sp.Matrix([[e, x], [sp.Integer(3), sp.sqrt(x + y)]])
    got = _xreplace(M, {x: z + 1})
    assert isinstance(got, sp.MatrixBase) and got == M.xreplace({x: z + 1})
    rate, var = fixture_rate(Tube([5e-5 * sp.cos(sp.Symbol("s")), 5e-5 * sp.sin(
        sp.Symbol("s")), 0.002 * sp.Symbol("s")], sp.Symbol("s"), (0.0, 20.0),
        axis=(0.0, 0.0, 1.0)), "perfect", moving=True, sigma_rate=500.0)
    rule = {_sigma: 0.0, var["e"][0]: 0}
    assert _xreplace(rate, rule) == rate.xreplace(rule)
