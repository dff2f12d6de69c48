"""analysis.kyp: the exact positive-real test against closed forms, a
narrow dip that a grid misses, the KYP LMI and a 40-digit evaluation of
the undeflated port (independent of the pencil and of the deflation)."""

import math

import numpy as np
import pytest
from scipy.signal import tf2ss

from analysis import kyp
from analysis.passivity import HandPort, hand_port, passivity

T = 1 / 300
C, CT, F, S = 0.004, 0.3, 2.0, 22360.68
BASE = dict(c=C, c_tau=CT, force=F, servo_period=T, error_scale=S)
TICK = dict(BASE, servo_delay=0.0, sensor_period=T, sensor_latency=0.0)
LATE = dict(BASE, servo_delay=0.0, sensor_period=T, sensor_latency=T)
LIFT = dict(BASE, servo_delay=0.0, sensor_period=10 * T, sensor_latency=10 * T)
BH = C * CT


def _a(kd):
    return C * (1 - CT) * F * S * kd / (1 - kd)


def _abcd(port):
    return port.A, port.B, port.C, port.D


def _contains(bounds, value, rtol=1e-12):
    lo, hi = bounds
    slack = rtol * abs(value)
    return lo - slack <= value <= hi + slack


# ------------------------------------------------------------ the deflation
@pytest.mark.parametrize("kw", [dict(LIFT, k_d=0.13), dict(TICK, k_d=0.3),
                                dict(LATE, k_d=0.3)])
def test_deflated_form_is_the_congruent_popov_function(kw):
    """Delta^H V' Phi_b V Delta (Phi_b from the port's own response) equals
    He X + b W^H W of the deflated realisation away from DC."""
    port = hand_port("path", "human", **kw)
    pv = kyp._Popov(*_abcd(port))
    assert pv.k == 1  # one DC zero: a constant force gives no steady velocity
    th = np.array([0.05, 0.7, 2.9])
    for b in (0.0, -40.0, 300.0):
        Phi = kyp.popov_matrix(*_abcd(port), b, th)
        He, G = pv.parts(th)
        for i, z in enumerate(np.exp(1j * th)):
            Dl = np.diag(np.r_[np.full(pv.k, 1 / (z - 1)), np.ones(pv.N - pv.k)])
            ref = Dl.conj().T @ pv.V.T @ Phi[i] @ pv.V @ Dl
            np.testing.assert_allclose(He[i] + b * G[i], ref, atol=1e-12 * np.abs(ref).max())


# ------------------------------------------------------------ closed forms
def test_pure_damper_ports():
    """Y = 1/B (no state): He Y + b |Y|^2 = (1 + b/B)/B, margin -B; two
    dampers side by side: -min(B_i)."""
    r = kyp.damping_margin(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                           np.array([[1 / 40.0]]))
    assert _contains(r[:2], -40.0, 1e-10) and r[2].holds
    r2 = kyp.damping_margin(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)),
                            np.diag([1 / 40.0, 1 / 7.0]))
    assert _contains(r2[:2], -7.0, 1e-10)
    assert kyp.circle_test(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                           np.array([[-1.0]])).holds is False


def test_pure_mass_port():
    """Backward-Euler mass, v[k] = v[k-1] + (T/m) f[k]: Y = (T/m) z/(z - 1),
    a pole at DC.  Re Y = T/(2m) and |Y|^2 = (T/m)^2/(4 sin^2(theta/2)) (by
    hand), so Re Y + b |Y|^2 = 0 at sin^2(theta/2) = -b T/(2m) for b < 0
    (the condition fails below it), and the damping margin is 0 (a mass has
    no damping of its own; -Re(1/Y) = -(m/T)(1 - cos) -> 0 at DC)."""
    m = 2.0
    A, B, Cm, D = np.eye(1), np.array([[T / m]]), np.eye(1), np.array([[T / m]])
    assert kyp.circle_test(A, B, Cm, D, 0.0).holds
    r = kyp.circle_test(A, B, Cm, D, -1.0)
    assert not r.holds
    th_c = 2 * math.asin(math.sqrt(1.0 * T / (2 * m)))
    assert r.crossings.max() == pytest.approx(th_c, rel=1e-9)
    assert 0 < r.witness < th_c
    lo, hi, _ = kyp.damping_margin(A, B, Cm, D)
    assert lo <= 0.0 <= hi and hi - lo < 1e-9


def test_mass_damper_port_margin_is_the_dc_limit():
    """k_d = 0 with a virtual mass: Y = beta_h beta_m z/(z - 1 + beta_m) (a
    mass-damper, test_passivity); -Re(1/Y) = -(1 - (1 - beta_m) cos)/(beta_h
    beta_m), largest at DC: the margin is -1/beta_h = -1/(c c_tau) exactly
    (the hidden hand position, at z = 1 when k_d = 0, is removed first)."""
    r = passivity("path", "human", k_d=0.0, virtual_mass=2.0, kd_grid=2, **TICK)
    assert r.method == "symplectic pencil" and r.passive
    assert _contains(r.damping_margin_bounds, -1 / BH, 1e-12)
    assert r.damping_margin == pytest.approx(-1 / BH, rel=1e-9)


def test_one_tick_latency_port_closed_forms():
    """Y = beta_h z (z - 1)/(z^2 - z + a T): -Re(1/Y) = -(1 - a T/2 - a T
    cos)/beta_h (by hand: Re 1/(z (z - 1)) = -1/2 - cos), so the margin is
    -(1 - 3 a T/2)/beta_h (at DC) and the port is positive real iff
    a T <= 2/3: kd_max = g/(1 + g) with g = (2/3)/(T c (1 - c_tau) F s)."""
    kd = 0.05
    r = passivity("path", "human", k_d=kd, kd_grid=20, **LATE)
    a = _a(kd)
    assert r.method == "symplectic pencil" and r.certified
    assert _contains(r.damping_margin_bounds, -(1 - 1.5 * a * T) / BH, 1e-12)
    g = (2 / 3) / (T * C * (1 - CT) * F * S)
    assert r.kd_max == pytest.approx(g / (1 + g), abs=2e-9)
    lo, hi = r.kd_max_bounds
    assert lo <= g / (1 + g) + 1e-12 and hi >= g / (1 + g) - 1e-12 and hi - lo < 2e-9


def test_tick_port_closed_form_margin_bracket():
    """Y = beta_h (z - 1)/(z - 1 + a T): -Re(1/Y) = -(1 - a T/2)/beta_h at
    every frequency (Phi_b = (b - b*) |W|^2: the degenerate case)."""
    kd = 0.3
    r = passivity("path", "human", k_d=kd, kd_grid=2, **TICK)
    assert _contains(r.damping_margin_bounds, -(1 - _a(kd) * T / 2) / BH, 1e-12)
    assert r.damping_margin == pytest.approx(-(1 - _a(kd) * T / 2) / BH, rel=2e-9)


@pytest.mark.parametrize("q,holds", [(1 - 1e-6, True), (1 + 1e-6, False),
                                     (-(1 - 1e-6), True), (-(1 + 1e-6), False)])
def test_first_order_boundary(q, holds):
    """Y = (z + q)/(z - p): Re Y |z - p|^2 = 1 - p q + (q - p) cos, >= 0 for
    all theta iff |q| <= 1 (|p| < 1; by hand).  Just outside, the failing
    band is ~1e-3 rad wide at pi (q > 1) or 0 (q < -1); the witness is
    checked by evaluating Y there."""
    p = 0.5
    A, B, Cm, D = tf2ss([1.0, q], [1.0, -p])
    r = kyp.circle_test(A, B, Cm, D)
    assert r.holds is holds
    if not holds:
        z = np.exp(1j * r.witness)
        assert ((z + q) / (z - p)).real < 0
        assert abs(r.witness - (math.pi if q > 0 else 0.0)) < 2e-3


def _dip_port(gamma):
    """gamma + r/(z - p) + conj, p = (1 - 1e-5) e^{j theta0}: a lightly
    damped mode whose real part dips by ~|r|/(1 - |p|) over ~1e-5 rad."""
    th0, eps = 1.0 + 0.5 * math.pi / 1025, 1e-5
    p = (1 - eps) * np.exp(1j * th0)
    r = 1e-6 * 1j * np.exp(1j * th0)
    # x = u/(z - p) in real and imaginary parts; y = 2 Re(r x) + gamma u
    A = np.array([[p.real, -p.imag], [p.imag, p.real]])
    abcd = (A, np.array([[1.0], [0.0]]), np.array([[2 * r.real, -2 * r.imag]]),
            np.array([[gamma]]))
    return abcd, th0, p, r


def test_narrow_dip_that_a_grid_misses():
    """The dip's depth by dense evaluation (2e6 points over theta0 +- 2e-4,
    independent of the pencil) sets gamma*; at gamma*(1 - 1e-4) the pencil
    finds the failing band (witness checked by evaluation) while a
    1025-point grid sees Re Y > 0 everywhere; at gamma*(1 + 1e-4) it holds."""
    (A, B, Cm, D), th0, p, r = _dip_port(0.0)
    th = th0 + np.linspace(-2e-4, 2e-4, 2_000_001)
    z = np.exp(1j * th)
    gstar = -float(np.min((r / (z - p) + np.conj(r) / (z - np.conj(p))).real))
    assert 0.05 < gstar < 0.2
    (A, B, Cm, D), *_ = _dip_port(gstar * (1 - 1e-4))
    out = kyp.circle_test(A, B, Cm, D)
    assert not out.holds
    zw = np.exp(1j * out.witness)
    assert kyp.popov_matrix(A, B, Cm, D, 0.0, [out.witness])[0, 0, 0].real < 0
    assert abs(out.witness - th0) < 1e-4 and abs(zw) == pytest.approx(1.0)
    grid = math.pi * (np.arange(1025) + 0.5) / 1025
    assert np.min(kyp.popov_matrix(A, B, Cm, D, 0.0, grid)[:, 0, 0].real) > 0
    (A, B, Cm, D), *_ = _dip_port(gstar * (1 + 1e-4))
    assert kyp.circle_test(A, B, Cm, D).holds


# ------------------------------------------------------------ cross-checks
def test_lifted_margin_pencil_lmi_and_40_digits():
    """Lifted camera port (N = 10, one frame latency, d = 0, k_d = 0.13):
    its margin is the DC limit of -lambda_min He Y^{-1}.  Three methods:
    the pencil's bracket; the KYP LMI (cvxpy, Clarabel); and mpmath at 40
    digits on the undeflated Y at theta = 4e-3, 2e-3, 1e-3, extrapolated
    to 0 in theta^2 (Richardson).  The 1025-point grid is below all three
    (it never reaches DC)."""
    import mpmath as mp

    port = hand_port("path", "human", k_d=0.13, **LIFT)
    lo, hi, test = kyp.damping_margin(*_abcd(port))
    assert test.holds and test.deflated == 1 and hi - lo <= 1e-9 * abs(hi)
    lmi = kyp.kyp_damping_margin(*_abcd(port))
    assert lmi["status"] == "optimal" and lmi["residual"] > -1e-7
    assert lmi["b"] == pytest.approx(hi, rel=1e-7)
    mp.mp.dps = 40
    A, B, Cm, D = (mp.matrix(x.tolist()) for x in _abcd(port))
    n = port.A.shape[0]

    def need(t):
        z = mp.exp(1j * mp.mpf(t))
        Yi = mp.inverse(Cm * mp.inverse(z * mp.eye(n) - A) * B + D)
        return -min(mp.eigh((Yi + Yi.H) / 2)[0])

    ths = [4e-3, 2e-3, 1e-3]
    M = mp.matrix([[1, t ** 2, t ** 4] for t in ths])
    b0 = float(mp.lu_solve(M, mp.matrix([need(t) for t in ths]))[0])
    assert b0 == pytest.approx(hi, rel=1e-8)
    from analysis.passivity import _damping_margin
    grid = math.pi * (np.arange(1025) + 0.5) / 1025
    assert _damping_margin(port, grid) < lo


def test_witness_past_kd_max_is_a_failing_frequency():
    """Past kd_max the result names a frequency where He Y < 0, checked by
    evaluating the port's response there."""
    g = (2 / 3) / (T * C * (1 - CT) * F * S)
    kd = g / (1 + g) + 0.01
    r = passivity("path", "human", k_d=kd, kd_grid=2, **LATE)
    assert not r.certified and r.witness_frequency is not None
    port = hand_port("path", "human", k_d=kd, **LATE)
    th = max(r.witness_frequency * port.dt, 1e-3)  # 0 = the DC limit
    assert kyp.popov_matrix(*_abcd(port), 0.0, [th])[0, 0, 0].real < 0
    assert r.damping_margin_bounds[0] > 0


def test_paper_path_margin_closed_form():
    """The paper's path (one servo tick, no feedthrough): the circle
    condition's margin is 1/(c c_tau) (notes/passive.md), bracketed by the
    pencil; not certifiable all the same (the damped port is unstable)."""
    r = passivity("path", "human")
    assert _contains(r.damping_margin_bounds, 1 / BH, 1e-12)
    assert not r.certified and "no feedthrough" in r.method


def test_handport_objects_are_accepted():
    """A HandPort built by hand (here the tick closed form) goes through
    circle_test like the port of hand_port."""
    kd = 0.3
    aT = _a(kd) * T
    p = HandPort(np.array([[1 - aT]]), np.array([[T * BH]]), np.array([[-_a(kd)]]),
                 np.array([[BH]]), T, T, 1, {})
    ref = hand_port("path", "human", k_d=kd, **TICK)
    np.testing.assert_allclose(p.response([0.3, 2.0]), ref.response([0.3, 2.0]), rtol=1e-12)
    assert kyp.circle_test(*_abcd(p)).holds


def _random_port(rng, n, m):
    A = rng.normal(size=(n, n))
    A *= rng.uniform(0.3, 0.9) / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-12)
    return A, rng.normal(size=(n, m)), rng.normal(size=(m, n)), rng.normal(size=(m, m))


def test_random_ports_agree_with_a_dense_grid():
    """Random stable ports (1-4 states, 1-3 inputs, poles within 0.9): the
    constant part is shifted so that min_theta lambda_min He Y, measured on
    an 8001-point grid, becomes +-delta (delta 1e-3 of the response's
    size); the pencil's decision must be the sign of delta, and the damping
    margin's bracket must hold the grid's largest pointwise need (a lower
    bound) to within the bracket."""
    rng = np.random.default_rng(13)
    th = np.linspace(0.0, math.pi, 8001)
    wrong = 0
    for _ in range(40):
        n, m = int(rng.integers(1, 5)), int(rng.integers(1, 4))
        A, B, Cm, D = _random_port(rng, n, m)
        lam = np.linalg.eigvalsh(kyp.popov_matrix(A, B, Cm, D, 0.0, th))[:, 0]
        scale = float(np.max(np.abs(lam))) + 1.0
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        D2 = D - (lam.min() - sign * 1e-3 * scale) * np.eye(m)
        r = kyp.circle_test(A, B, Cm, D2)
        wrong += r.holds != (sign > 0)
        if r.holds:
            continue
        # the witness fails when evaluated directly
        assert np.linalg.eigvalsh(kyp.popov_matrix(A, B, Cm, D2, 0.0, [r.witness]))[0, 0] < 0
    assert wrong == 0
    # margins of positive-real random ports against the grid's pointwise need
    for _ in range(15):
        m = int(rng.integers(1, 3))
        A, B, Cm, D = _random_port(rng, int(rng.integers(1, 4)), m)
        D = D + (5.0 + np.abs(D).sum()) * np.eye(m)  # Y nonsingular on the circle
        out = kyp.damping_margin(A, B, Cm, D)
        assert out is not None
        lo, hi, _ = out
        Y = kyp._response(A, B, Cm, D, th)
        Yi = np.linalg.inv(Y)
        need = -np.linalg.eigvalsh(0.5 * (Yi + np.conj(np.swapaxes(Yi, 1, 2))))[:, 0]
        assert need.max() <= hi + 1e-9 * abs(hi)
        assert need.max() >= lo - 1e-5 * max(abs(lo), 1.0)  # 8001 points: near the max


def test_controller_scan_of_a_lag_port_is_all_certified():
    """k_d = 0, d = 0: with one element the port is the first-order lag
    beta_h beta z/(z - 1 + beta) (test_passivity), Re = beta_h beta (1 -
    (1 - beta) cos)/|.|^2 > 0: every grid value of each scan is certified."""
    r = passivity("path", "human", k_d=0.0, kd_grid=2, scan_controller=True, **TICK)
    for name in ("force_filter_hz", "virtual_mass", "velocity_bandwidth_hz"):
        assert all(r.controller_scan[name]["certified"]), name
    assert r.controller_scan["velocity_bandwidth_hz"]["min"] == pytest.approx(0.1)


@pytest.mark.slow
def test_scan_boundary_of_the_force_filter():
    """Lifted camera port (d = 0, k_d = 0.13): the smallest certified
    cut-off's boundary is bracketed; at the failing end the damped-port
    criterion fails at a named frequency (checked by evaluating He Y
    there), at the certified end a 20001-point grid of He Y is >= 0."""
    kw = dict(LIFT, k_d=0.13)
    r = passivity("path", "human", kd_grid=2, scan_controller=True, **kw)
    good, bad = r.controller_scan["force_filter_hz"]["bounds"]
    assert bad < good < r.controller_scan["force_filter_hz"]["min"]
    assert good - bad <= 1e-5 * good
    port = hand_port("path", "human", force_filter_hz=bad, **kw)
    rb = passivity("path", "human", kd_grid=2, force_filter_hz=bad, **kw)
    assert not rb.certified and rb.witness_frequency is not None
    th = max(rb.witness_frequency * port.dt, 1e-4)
    assert np.linalg.eigvalsh(kyp.popov_matrix(*_abcd(port), 0.0, [th]))[0, 0] < 0
    pg = hand_port("path", "human", force_filter_hz=good, **kw)
    lam = np.linalg.eigvalsh(kyp.popov_matrix(*_abcd(pg), 0.0,
                                              np.linspace(1e-4, math.pi, 20001)))[:, 0]
    assert lam.min() >= -1e-10 * np.abs(pg.response([0.5])).max()
