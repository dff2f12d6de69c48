"""The m x m loop of any fixture (symbolic.fixture_mimo, issue 14).

References:
* decoupled fixtures (point, plane): ``I_m (x) A`` with ``A`` the
  paper's straight-path plant of ``symbolic.plants.plant_arrays`` (the
  per-task derivation of ``symbolic/derive.py``, an independent code path),
  and the closed form ``A = (1 - T a) I`` without delays;
* m = 1 fixtures: ``fixture_plant_arrays`` (the scalar assembly);
* a helix tube (coupled, a frame turning at 4 rad/s about the tangent): the
  growth rate of small perturbations in the generic nonlinear simulator
  (``models/fixtures/simulate.py``), an independent computation.
"""

import numpy as np
import pytest
import sympy as sp

from models.fixtures import Circle, Line, Plane, Point, SinePath, Tube
from models.params import paper_design
from symbolic.fixture_mimo import fixture_mimo_arrays
from symbolic.fixture_plants import fixture_plant_arrays
from symbolic.plants import plant_arrays

_CTRL = dict(force_filter_hz=5.0, virtual_mass=1.0, velocity_bandwidth_hz=10.0)


def _kw(user):
    kw = paper_design("path", user)
    kw.pop("k_d")
    return kw


def _helix_tube():
    # radius 0.05 mm, pitch 2 mm/rad: curvature 12.5 /m (a small steady
    # offset), torsion 500 /m (the frame turns at 4 rad/s at c F = 8 mm/s)
    s = sp.Symbol("s")
    return Tube([5e-5 * sp.cos(s), 5e-5 * sp.sin(s), 0.002 * s], s, (0.0, 20.0),
                axis=(0.0, 0.0, 1.0))


def test_closed_form_without_delays():
    # perfect user, no delay, camera every tick: e[k+1] = (1 - T a) e[k] per
    # component, a = c (1 - c_tau) F s k_d / (1 - k_d)
    c, ct, F, s, T, kd = 0.004, 0.3, 2.0, 22360.68, 1 / 300, 0.3
    pa = fixture_mimo_arrays(Point((0.0, 0.01, 0.0)), "perfect", c=c, c_tau=ct, k_d=kd,
                             force=F, servo_period=T, error_scale=s)
    a = c * (1 - ct) * F * s * kd / (1 - kd)
    np.testing.assert_allclose(pa.A, (1 - T * a) * np.eye(3), rtol=1e-12, atol=1e-15)
    assert pa.B.shape == (3, 3) and pa.C.shape == (3, 3) and pa.D.shape == (3, 3)


@pytest.mark.parametrize("user, extra", [("perfect", {}), ("human", {}),
                                         ("human", _CTRL),
                                         ("human", dict(arm_mass=0.554, arm_damping=6.45,
                                                        arm_stiffness=135.0))])
@pytest.mark.parametrize("fixture", [Point((0.0, 0.01, 0.0)), Plane(normal=(0.0, 0.6, 0.8))])
def test_decoupled_fixtures_are_copies_of_the_line(fixture, user, extra):
    kw = _kw(user)
    kd = np.array([0.05, 0.15])
    pm = fixture_mimo_arrays(fixture, user, k_d=kd, **kw, **extra)
    ref = plant_arrays("path", user, k_d=kd, **kw, **extra)
    m = fixture.m
    eye = np.eye(m)
    for i in range(2):
        for got, want in ((pm.A, ref.A), (pm.B, ref.B), (pm.C, ref.C)):
            np.testing.assert_allclose(got[i], np.kron(eye, want[i]), rtol=0,
                                       atol=1e-12 * max(1.0, np.abs(want[i]).max()))
    assert len(pm.state_names) == m * ref.n_states
    assert pm.state_names[0] == "e:0" and pm.state_names[-1] == f"{ref.state_names[-1]}:{m - 1}"


@pytest.mark.parametrize("fixture", [Circle(radius=0.02), SinePath(), Line()])
@pytest.mark.parametrize("user", ["perfect", "human"])
def test_one_component_equals_the_scalar_assembly(fixture, user):
    kw = _kw(user)
    extra = {} if user == "perfect" else dict(arm_mass=0.554, arm_damping=6.45,
                                              arm_stiffness=135.0, force_filter_hz=5.0)
    pm = fixture_mimo_arrays(fixture, user, k_d=0.1, **kw, **extra)
    ps = fixture_plant_arrays(fixture, user, k_d=0.1, **kw, **extra)
    for got, want in ((pm.A, ps.A), (pm.B, ps.B), (pm.C, ps.C)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1, np.abs(want).max()))


def test_loop_and_closed_kinds_agree():
    import control

    kw = _kw("human")
    loop = fixture_mimo_arrays(Point(), "human", kind="loop", k_d=0.1, **kw)
    closed = fixture_mimo_arrays(Point(), "human", kind="closed", k_d=0.1, **kw)
    sys = control.ss(loop.A, loop.B, loop.C, loop.D, loop.dt)
    fb = control.feedback(sys, np.eye(3))  # negative: closed == feedback(loop, I)
    np.testing.assert_allclose(fb.A, closed.A, atol=1e-12)


def test_bad_input_names_the_argument():
    kw = _kw("perfect")
    with pytest.raises(ValueError, match="kind='open'"):
        fixture_mimo_arrays(Point(), "perfect", kind="open", k_d=0.1, **kw)
    with pytest.raises(ValueError, match="k_d"):
        fixture_mimo_arrays(Point(), "perfect", k_d=1.5, **kw)
    with pytest.raises(ValueError, match="velocity_bandwidth_hz"):
        fixture_mimo_arrays(Circle(), "perfect", k_d=0.1, velocity_bandwidth_hz=5.0, **kw)
    with pytest.raises(TypeError):
        fixture_mimo_arrays(Point(), "perfect", k_d=0.1, banana=1, **kw)


def _growth(fixture, kd, duration=3.0, e0=1e-6, skip=2, **kw):
    """Growth rate (1/s) of a small perturbation in the nonlinear simulator
    (``simulate_fixture`` with ``kw``): the difference of two runs (error
    e0 on component 0 and none), its envelope over 10-frame windows, least
    squares on its logarithm after the first ``skip`` windows."""
    from models.fixtures import simulate_fixture

    z = [0.0] * fixture.m
    z1 = list(z)
    z1[0] = e0
    r0 = simulate_fixture(fixture, duration=duration, initial_error=z, k_d=kd, **kw)
    r1 = simulate_fixture(fixture, duration=duration, initial_error=z1, k_d=kd, **kw)
    amp = np.linalg.norm(r1.error - r0.error, axis=1)
    K = len(amp) // 10 * 10
    env = amp[:K].reshape(-1, 10).max(axis=1)
    t = r0.time[:K].reshape(-1, 10)[:, 0]
    return float(np.polyfit(t[skip:], np.log(env[skip:]), 1)[0])


@pytest.mark.slow
def test_helix_tube_coupled_loop_against_the_simulator():
    # measured (load 6): simulator -1.554 / -0.593 / +0.278 1/s at k_d 0.175 /
    # 0.185 / 0.195; the transported model -1.440 / -0.530 / +0.347, the
    # static one +0.423 / +1.259 / +2.070 (it is wrong by first order in the
    # frame's turn over the delays)
    tube = _helix_tube()
    kw = _kw("perfect")
    rate = {}
    for kd in (0.185, 0.195):
        pm = fixture_mimo_arrays(tube, "perfect", k_d=kd, **kw)
        ps = fixture_mimo_arrays(tube, "perfect", k_d=kd, transport=False, **kw)
        assert np.max(np.abs(pm.A[:3, 3:])) > 1e-3  # coupled
        lr = [np.log(np.max(np.abs(np.linalg.eigvals(p.A)))) / p.dt for p in (pm, ps)]
        rate[kd] = (_growth(tube, kd), *lr)
    for kd, (sim, moving, static) in rate.items():
        assert abs(sim - moving) < 0.15, (kd, sim, moving)
        assert abs(sim - static) > 1.5, (kd, sim, static)
    # boundaries by linear interpolation of the growth rate: within 1 %
    (s1, m1, _), (s2, m2, _) = rate[0.185], rate[0.195]
    kb_sim = 0.185 + 0.01 * s1 / (s1 - s2)
    kb_mod = 0.185 + 0.01 * m1 / (m1 - m2)
    assert abs(kb_sim / kb_mod - 1) < 0.01, (kb_sim, kb_mod)


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_tick_matrices_reduce_to_kappa_for_one_component(user):
    # the complex-step derivatives of the lambdified rate against the sympy
    # derivative of fixture_rotation_factor (circle R = 20 mm, m = 1)
    from symbolic.fixture_derive import (_ARGS, fixture_linearise, fixture_rotation_factor,
                                         fixture_tick_matrices)

    circ = Circle(radius=0.02)
    args = (0.004, 0.3, 0.1, 2.0, 22360.68, 300.0 if user == "human" else 0.0)
    f = fixture_tick_matrices(circ, user)
    lin = fixture_linearise(circ, user)
    bm = float(sp.lambdify(_ARGS, lin.B_m[0, 0])(*args))
    km = fixture_rotation_factor(circ, user, "m")
    for age in (0, 5, 11):
        assert f(*args, 1 / 300, age, "m")[0, 0] == pytest.approx(
            float(km(*args, 1 / 300, age)) * bm, rel=1e-12)
    if user == "human":
        bh = float(sp.lambdify(_ARGS, lin.B_h[0, 0])(*args))
        kh = fixture_rotation_factor(circ, user, "h")
        assert f(*args, 1 / 300, 1, "h")[0, 0] == pytest.approx(
            float(kh(*args, 1 / 300, 1.0)) * bh, rel=1e-12)
    # a straight reference has no per-tick matrices
    assert fixture_tick_matrices(Plane(), user) is None


@pytest.mark.slow
def test_helix_tube_operator_with_arm_and_filter_against_the_simulator():
    # the generic simulator with the canonical operator (K_h 300 N/m, 0.15 s),
    # the van Beek arm and a 5 Hz force filter, against the m x m linear model.
    # Measured (load ~18): simulator -0.851 / +0.448 1/s at k_d 0.185 / 0.20,
    # linear -0.832 / +0.503; without arm and filter -0.693 / +0.602 against
    # -0.703 / +0.601
    from analysis.mimo import fixture_mimo_stable_kd_intervals

    tube = _helix_tube()
    kw = _kw("human")
    extra = dict(force_filter_hz=5.0, arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)
    rates = {}
    for kd in (0.185, 0.20):
        sim = _growth(tube, kd, user="human", duration=2.5, skip=3, **extra)
        pm = fixture_mimo_arrays(tube, "human", k_d=kd, **kw, **extra)
        lin = float(np.log(np.max(np.abs(np.linalg.eigvals(pm.A)))) / pm.dt)
        assert abs(sim - lin) < 0.15, (kd, sim, lin)
        rates[kd] = sim
    kb_sim = 0.185 + 0.015 * rates[0.185] / (rates[0.185] - rates[0.20])
    st = fixture_mimo_stable_kd_intervals(tube, "human", **kw, **extra)
    assert st.certified and st.method == "structured"  # 100 states: analysis/rankm.py
    kb = st.intervals[0][1]
    assert abs(kb_sim / kb - 1) < 0.01, (kb_sim, kb)


def test_generic_simulator_operator_keywords():
    from models.fixtures import simulate_fixture

    with pytest.raises(ValueError, match="user='human'"):
        simulate_fixture(Line(), duration=0.1, human_gain=100.0)
    with pytest.raises(ValueError, match="user='robot'"):
        simulate_fixture(Line(), duration=0.1, user="robot")
    with pytest.raises(ValueError, match="force_filter_hz"):
        simulate_fixture(Line(), duration=0.1, force_filter_hz=-1.0)
    with pytest.raises(ValueError, match="human_delay"):
        simulate_fixture(Line(), duration=0.1, user="human", human_delay=0.001)
    run = simulate_fixture(Line(), duration=0.2, user="human", initial_error=[1e-5],
                           virtual_mass=1.0, velocity_bandwidth_hz=10.0)
    assert run.keywords["user"] == "human" and np.all(np.isfinite(run.error))


@pytest.mark.slow
def test_generic_simulator_operator_on_the_line_matches_the_linear_model():
    # the straight line: the linear model is plant_arrays('path', 'human')
    # (the paper's derivation); growth rates of a small perturbation near the
    # boundary (far inside, the fast decay reaches the subdominant modes).
    # Measured: -1.254 / +0.976 1/s against -1.223 / +1.024 at k_d 0.18 / 0.205
    kw = _kw("human")
    for kd in (0.18, 0.205):
        sim = _growth(Line(), kd, user="human", force_filter_hz=5.0, duration=3.0, skip=3)
        pa = plant_arrays("path", "human", k_d=kd, force_filter_hz=5.0, **kw)
        lin = float(np.log(np.max(np.abs(np.linalg.eigvals(pa.A)))) / pa.dt)
        assert abs(sim - lin) < 0.15, (kd, sim, lin)


def _tick_by_node(fixture, user):
    """The per-tick quadrature of ``fixture_tick_matrices`` node by node (one
    evaluation of the rate's complex-step derivatives a Gauss-Legendre node)."""
    from symbolic import fixture_derive as fd
    from symbolic.fixture_cache import cached_derivation

    rate_s = fd.local_sigma_rate(fixture)
    fns, _, _ = cached_derivation(fixture, user, "tick_matrices",
                                  lambda: fd._tick_functions(fixture, user, rate_s),
                                  sigma_rate=float(rate_s))
    at = fd._tick_jacobians(fns["rate"], fixture.m, user)

    def by_node(*a, term):
        args = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in a))
        out = np.zeros(args[0].shape + (fixture.m, fixture.m))
        for xg, wg in zip(fd._GL_NODES, fd._GL_WEIGHTS):
            out += 0.5 * wg * at(term, args[:7], 0.5 * args[6] * (xg + 1.0), args[7])
        return out
    return by_node


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_tick_matrices_are_the_node_by_node_quadrature(user):
    """fixture_tick_matrices evaluates the rate at the 24 nodes in one call
    (a leading axis); the reference is the same quadrature one node at a
    time: the same matrices to rounding (bitwise on the circle and the
    tube at the points tried; on the sine, whose B_e is rounding noise of
    1e-22, within 4.5e-18 of the call's largest entry), the same shapes, at
    scalar and array arguments (the helix tube, m = 2, a turning frame;
    a circle; the sine's frozen model)."""
    from models.fixtures import Helix
    from symbolic.fixture_derive import fixture_tick_matrices

    rng = np.random.default_rng(5)
    terms = ("e", "m", "h") if user == "human" else ("e", "m")
    worst = 0.0
    for fx in (Helix(), Circle(radius=0.02), SinePath()):
        f, ref = fixture_tick_matrices(fx, user), _tick_by_node(fx, user)
        for shape in ((), (4,), (2, 3)):
            a = [rng.uniform(0.001, 0.01, shape), rng.uniform(0, 0.9, shape),
                 rng.uniform(0.01, 0.95, shape), rng.uniform(0.1, 5, shape),
                 rng.uniform(1, 3e4, shape), rng.uniform(0, 500, shape),
                 rng.uniform(1e-3, 0.05, shape), rng.integers(0, 20, shape) * 1.0]
            got = {t: f(*a, t) for t in terms}
            want = {t: ref(*a, term=t) for t in terms}
            scale = max(float(np.max(np.abs(w))) for w in want.values())
            for t in terms:
                assert got[t].shape == want[t].shape == np.shape(a[0]) + (fx.m, fx.m)
                worst = max(worst, float(np.max(np.abs(got[t] - want[t]))) / scale)
    assert worst <= 4 * np.finfo(float).eps  # measured 4.5e-18
