"""The cone's rotating error frame: sympy derivation, finite differences of
the numeric law with the exact rotation, and the simulator.

Hand derivation (the reference of these tests).  On the reference the tool
turns about base z at ``Omega = c F`` (eq. 8 with ``f = F e3``), i.e. by
``alpha = c F T`` per tick.  A command formed from a sample taken ``A``
ticks before the tick in which it is applied is an angular velocity
``omega = Omega e3 + dw e_phi(phi - A alpha)`` (eq. 16: ``z_m x n_m`` is
along the azimuthal direction at the sample's azimuth).  During the
application tick the tool is at azimuth ``phi + Omega tau`` and the cone
angle changes at ``dw cos(A alpha + Omega tau)`` (only the component along
the current ``e_phi`` tilts the axis), so over the tick

    kappa(A) = (1/T) int_0^T cos(A alpha + Omega tau) d tau
             = (sin((A + 1) alpha) - sin(A alpha)) / alpha

multiplies the static per-tick gain; first order in the error is exact (a
rotation about e3 leaves the cone angle unchanged whatever the state).  The
fixture's command formed at tick ``i`` of a frame has ``A = d + L N + i``;
the human's corrective torque is about ``e_phi`` of the tick it is formed
in (models/simulate/rcmloop.py: ``fb = (-Kh * eh) * ephi`` with ``ephi`` of the
current tool axis and ``eh`` the error ``d_h`` ticks old), so its ``A = d``.
The straight path has no such effect (its normal does not turn).
"""

import numpy as np
import pytest
import sympy as sp

from models import fixture_velocity
from models.simulate import simulate
from symbolic import closed_loop, loop_gains, plant_arrays, rotation_factors
from symbolic.derive import SYMBOLS as S
from symbolic.derive import (
    DELTA,
    numeric_coefficients,
    numeric_rotation_factor,
    rotating_frame,
    rotating_rate,
)


def _kappa(age, alpha):
    """The hand-derived factor of the module docstring."""
    return (np.sin((age + 1) * alpha) - np.sin(age * alpha)) / alpha


# --------------------------------------------------------------------------
# sympy
# --------------------------------------------------------------------------
@pytest.mark.parametrize("user", ["perfect", "human"])
def test_sympy_factor_is_the_hand_derivation(user):
    rf = rotating_frame("rcm", user)
    al, Am, Ah = S["alpha"], S["A_m"], S["A_h"]
    hand = (sp.sin((Am + 1) * al) - sp.sin(Am * al)) / al
    assert sp.simplify(rf.kappa_m - hand) == 0
    assert sp.simplify(sp.expand_trig(rf.kappa_product - hand)) == 0
    assert rf.rate_symbol == S["Omega"]
    assert sp.simplify(rf.rate_value - S["c"] * S["F"]) == 0
    # the reference is a pure rotation about base z
    assert list(rf.reference_velocity[:5]) == [0] * 5
    # rate coefficients along the reference: static value times the cosine
    # of the turn since the sample
    Om, T, tau = S["Omega"], S["T"], S["tau"]
    b_m0 = rf.beta_m.subs({tau: 0, Am: 0})
    assert sp.simplify(rf.beta_m - b_m0 * sp.cos(Om * (Am * T + tau))) == 0
    assert b_m0.free_symbols.isdisjoint({Om, tau, Am})
    assert rf.beta_e == 0
    if user == "human":
        assert sp.simplify(rf.kappa_h - hand.subs(Am, Ah)) == 0
        b_h0 = rf.beta_h.subs({tau: 0, Ah: 0})
        assert sp.simplify(rf.beta_h - b_h0 * sp.cos(Om * (Ah * T + tau))) == 0
    else:
        assert rf.kappa_h == 1 and rf.beta_h == 0
    # age 0: the exact-rotation sinc; first order at a fixed turn Delta
    assert sp.simplify(rf.kappa_m.subs(Am, 0) - sp.sin(al) / al) == 0
    assert sp.simplify(rf.kappa_series
                       - (sp.cos(DELTA) - al * sp.sin(DELTA) / 2)) == 0


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_path_has_no_rotating_frame(user):
    """Straight reference: the rate does not depend on where along the line
    the tool is, when the sample was taken, or the time into the tick."""
    rf = rotating_frame("path", user)
    assert rf.kappa_m == 1 and rf.kappa_h == 1 and not rf.rotates
    free = rotating_rate("path", user).free_symbols
    assert free.isdisjoint({S["sigma"], S["V"], S["A_m"], S["tau"]})
    assert numeric_rotation_factor("path", user) is None
    km, kh = rotation_factors("path", user, c=0.004, c_tau=0.3, k_d=0.5,
                              force=2.0, servo_period=1 / 300,
                              servo_delay=1 / 300, sensor_period=1 / 30,
                              sensor_latency=1 / 30)
    assert np.all(km == 1.0) and km.shape == (10,) and float(kh) == 1.0


@pytest.mark.slow
def test_telescoping_frame_sum():
    """The per-frame gain sum_i kappa(A0 + i), i < N, telescopes to
    (sin((A0 + N) alpha) - sin(A0 alpha)) / alpha = N cos((A0 + N/2) alpha)
    sinc-like: the mean turn is the brief's Delta = alpha (d + L N + N/2)."""
    al = S["alpha"]
    kap = rotating_frame("rcm", "perfect").kappa_m
    for A0, N in ((0, 1), (3, 4), (11, 10)):
        tot = sum(kap.subs(S["A_m"], A0 + i) for i in range(N))
        ref = (sp.sin((A0 + N) * al) - sp.sin(A0 * al)) / al
        assert sp.simplify(tot - ref) == 0
        prod = 2 * sp.cos((A0 + sp.Rational(N, 2)) * al) * sp.sin(N * al / 2) / al
        assert sp.simplify(sp.expand_trig(ref - prod)) == 0


# --------------------------------------------------------------------------
# finite differences of the numeric law with the exact rotation
# --------------------------------------------------------------------------
def _sph(theta, phi):
    return np.array([np.sin(theta) * np.cos(phi),
                     np.sin(theta) * np.sin(phi), np.cos(theta)])


def _rodrigues(w):
    th = np.linalg.norm(w)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def _step(e, e_m, f_h, p, gamma, phi, A_m, A_h):
    """One application tick of the cone with the exact rotation exp(T[w]x).

    Tool at cone angle gamma + e, azimuth phi; the fixture's held sample was
    taken A_m ticks earlier (azimuth phi - A_m alpha) at measured deviation
    e_m; the human's torque f_h is about e_phi of A_h ticks earlier.  Law:
    models.fixture_velocity (eqs. 8, 11), D = e6 (eq. 12), u = [0; z_m x n_m]
    (eq. 16).  Returns the new cone-angle deviation.
    """
    alpha = p["c"] * p["force"] * p["T"]
    z = _sph(gamma + e, phi)
    phi_m = phi - A_m * alpha
    z_m, n_m = _sph(gamma + e_m, phi_m), _sph(gamma, phi_m)
    phi_h = phi - A_h * alpha
    e3 = np.array([0.0, 0.0, 1.0])
    eh = np.array([-np.sin(phi_h), np.cos(phi_h), 0.0])
    f6 = np.concatenate([np.zeros(3), p["force"] * e3 + f_h * eh])
    u6 = np.concatenate([np.zeros(3), np.cross(z_m, n_m)])
    D6 = np.array([0, 0, 0, 0, 0, 1.0])
    w = fixture_velocity(f6, D6, u6, c=p["c"], c_tau=p["c_tau"],
                         k_d=p["k_d"])[3:]
    znew = _rodrigues(p["T"] * w) @ z
    return float(np.arccos(znew[2]) - gamma)


def test_exact_rotation_finite_differences_at_random_ages():
    """Central differences (steps 1e-5 of the scale where the law bends) of
    the exact-rotation tick: d e+/d e_m = T beta_m kappa(A_m),
    d e+/d f_h = T beta_h kappa(A_h), d e+/d e = 1, to relative 1e-6.  The
    brief's first guess cos(A alpha) (no half-tick, no sinc) is off by more
    than 1e-3 at some of these points."""
    rng = np.random.default_rng(61)
    coef = numeric_coefficients("rcm", "human")
    kap = numeric_rotation_factor("rcm", "human")
    worst_cos = 0.0
    for _ in range(30):
        p = dict(c=rng.uniform(1, 10), c_tau=rng.uniform(0.05, 0.95),
                 k_d=rng.uniform(0.02, 0.9), force=rng.uniform(0.05, 1.0),
                 T=rng.uniform(1e-3, 1e-2))
        gamma, phi = rng.uniform(0.2, 1.3), rng.uniform(-np.pi, np.pi)
        A_m, A_h = int(rng.integers(0, 40)), int(rng.integers(0, 10))
        hm = 1e-5 * (1 - p["k_d"]) / p["k_d"]
        hf = 1e-5 * p["force"]

        def fd(i, h):
            dx = np.zeros(3)
            dx[i] = h
            return (_step(*dx, p, gamma, phi, A_m, A_h)
                    - _step(*(-dx), p, gamma, phi, A_m, A_h)) / (2 * h)

        _, bm, bh = (float(b) for b in coef(p["c"], p["c_tau"], p["k_d"],
                                            p["force"], 1.0, 0.0))
        args = (p["c"], p["c_tau"], p["k_d"], p["force"], 1.0, 0.0, p["T"])
        alpha = p["c"] * p["force"] * p["T"]
        for i, h, b, A in ((1, hm, bm, A_m), (2, hf, bh, A_h)):
            J = fd(i, h)
            ref = p["T"] * b * _kappa(A, alpha)
            assert abs(J - ref) <= 1e-6 * abs(ref), (J, ref, A, alpha)
            assert float(kap(*args, A)) == pytest.approx(_kappa(A, alpha),
                                                         rel=1e-12)
            worst_cos = max(worst_cos, abs(J / (p["T"] * b * np.cos(A * alpha))
                                           - 1))
        assert abs(fd(0, hm) - 1.0) < 1e-8
    assert worst_cos > 1e-3


# --------------------------------------------------------------------------
# the canonical simulator
# --------------------------------------------------------------------------
def _sim_errors(user, kw, duration):
    r = simulate("rcm", user, canonical=True, initial_error=1e-6,
                 duration=duration, record_stride=1, progress=False, **kw)
    assert not bool(r.diverged)
    return np.asarray(r.errors, dtype=float)


def _dominant_ar_pole(y, order):
    """Largest root of the least-squares AR(order) fit of a sequence y
    (exact for noise-free output of a linear system of that order)."""
    K = np.arange(order, len(y) - 1)
    X = np.stack([y[K - i] for i in range(order)], axis=1)
    c, *_ = np.linalg.lstsq(X, y[K + 1], rcond=None)
    return np.abs(np.roots(np.r_[1.0, -c])).max()


def test_simulator_per_tick_gain_and_decay_rate_n1():
    """N = 1, 10 ticks of servo delay at 2 N m (alpha = 1/30 rad per tick):
    the simulator's increments e[k+1] - e[k] regressed on e[k - d] give the
    per-tick gain T a kappa(d) to relative 1e-6 (6 % below the old T a),
    and the dominant pole of an AR fit of the simulated error has the decay
    rate ln(rho)/T of the plant to relative 1e-6."""
    T, d = 1 / 300, 10
    kw = dict(c=5.0, c_tau=0.0, k_d=0.3, force=2.0, servo_period=T,
              servo_delay=d * T)
    e = _sim_errors("perfect", kw, 1.5)
    k = np.arange(3 * d, len(e) - 1)
    gain = -((e[k + 1] - e[k]) @ e[k - d]) / (e[k - d] @ e[k - d])
    a, _ = loop_gains("rcm", "perfect", c=5.0, c_tau=0.0, k_d=0.3, force=2.0)
    ref = T * float(a) * _kappa(d, 5.0 * 2.0 * T)
    assert gain == pytest.approx(ref, rel=1e-6)
    assert abs(gain / (T * float(a)) - 1) > 0.05  # the old model
    rho = np.abs(closed_loop("rcm", "perfect", **kw).poles()).max()
    rho_sim = _dominant_ar_pole(e[3 * d:], d + 1)
    assert np.log(rho_sim) / T == pytest.approx(np.log(rho) / T, rel=1e-6)


def test_simulator_per_phase_gains_lifted_n4():
    """N = 4 ticks per frame, L = 1, d = 3: the command formed at tick i of
    a frame acts with kappa(d + L N + i); regressed per phase on the held
    sample.  The lifted plant's spectral radius matches the AR fit of the
    frame-rate samples e[jN]."""
    T, d, N, L = 1 / 300, 3, 4, 1
    kw = dict(c=5.0, c_tau=0.2, k_d=0.15, force=2.0, servo_period=T,
              servo_delay=d * T, sensor_period=N * T,
              sensor_latency=L * N * T)
    e = _sim_errors("perfect", kw, 1.5)
    a, _ = loop_gains("rcm", "perfect", c=5.0, c_tau=0.2, k_d=0.15, force=2.0)
    alpha = 5.0 * 2.0 * T
    k = np.arange(4 * (d + (L + 1) * N), len(e) - 1)
    formed = k - d  # tick the applied command was formed in
    sample = ((formed // N) - L) * N  # its held sample
    km, _ = rotation_factors("rcm", "perfect", **kw)
    for i in range(N):
        sel = formed % N == i
        x, y = e[sample[sel]], e[k[sel] + 1] - e[k[sel]]
        gain = -(y @ x) / (x @ x)
        ref = T * float(a) * _kappa(d + L * N + i, alpha)
        assert gain == pytest.approx(ref, rel=1e-6), i
        assert float(km[i]) == pytest.approx(_kappa(d + L * N + i, alpha),
                                             rel=1e-12)
    pa = plant_arrays("rcm", "perfect", **kw)
    rho = np.abs(np.linalg.eigvals(pa.A)).max()
    frames = e[::N][4:]
    rho_sim = _dominant_ar_pole(frames, pa.n_states)
    assert np.log(rho_sim) == pytest.approx(np.log(rho), rel=1e-6)


def test_simulator_human_term_rotates_by_servo_delay_only():
    """Canonical human (true error, d_h = 30 ticks), d = 2: regressing the
    increments on e[k - d] (fixture, N = 1, L = 0) and e[k - d - d_h]
    (human) gives T a kappa(d) and T h kappa(d): the human's torque axis is
    the azimuthal direction when it is formed, so its age is d, not
    d + d_h (kappa(32) = 0.47 would be far off)."""
    T, d, dh = 1 / 300, 2, 30
    kw = dict(c=5.0, c_tau=0.5, k_d=0.1, force=2.0, servo_period=T,
              servo_delay=d * T, human_gain=1.0, human_delay=dh * T)
    e = _sim_errors("human", kw, 1.5)
    k = np.arange(2 * (d + dh), len(e) - 1)
    X = np.stack([e[k - d], e[k - d - dh]], axis=1)
    g, *_ = np.linalg.lstsq(X, e[k + 1] - e[k], rcond=None)
    a, h = loop_gains("rcm", "human", c=5.0, c_tau=0.5, k_d=0.1, force=2.0,
                      human_gain=1.0)
    alpha = 5.0 * 2.0 * T
    assert -g[0] == pytest.approx(T * float(a) * _kappa(d, alpha), rel=1e-6)
    assert -g[1] == pytest.approx(T * float(h) * _kappa(d, alpha), rel=1e-6)
    km, kh = rotation_factors("rcm", "human", **kw)
    assert float(kh) == pytest.approx(_kappa(d, alpha), rel=1e-12)
    rho = np.abs(closed_loop("rcm", "human", **kw).poles()).max()
    rho_sim = _dominant_ar_pole(e[2 * (d + dh):], 1 + d + dh)
    assert np.log(rho_sim) == pytest.approx(np.log(rho), rel=1e-6)


# --------------------------------------------------------------------------
# the vectorised evaluator
# --------------------------------------------------------------------------
def test_rotating_plant_broadcasts_like_single_points():
    """Parameter grids (k_d x force x c): the per-tick factors broadcast
    with the points; each point equals its own scalar evaluation, and each
    tick factor its hand value."""
    T = 1 / 300
    kw = dict(c_tau=0.3, servo_period=T, servo_delay=2 * T,
              sensor_period=3 * T, sensor_latency=3 * T, human_gain=0.4,
              human_delay=4 * T)
    kd = np.array([0.05, 0.2, 0.5])[:, None, None]
    F = np.array([0.2, 1.0, 3.0, 5.0])[None, :, None]
    c = np.array([2.0, 5.0])[None, None, :]
    pa = plant_arrays("rcm", "human", k_d=kd, force=F, c=c, **kw)
    km, kh = rotation_factors("rcm", "human", k_d=kd, force=F, c=c, **kw)
    assert pa.A.shape[:3] == (3, 4, 2) and km.shape == (3, 4, 2, 3)
    for i in range(3):
        for j in range(4):
            for m in range(2):
                one = plant_arrays("rcm", "human", k_d=float(kd[i, 0, 0]),
                                   force=float(F[0, j, 0]),
                                   c=float(c[0, 0, m]), **kw)
                np.testing.assert_allclose(pa.A[i, j, m], one.A, rtol=0,
                                           atol=1e-14)
                alpha = float(F[0, j, 0] * c[0, 0, m]) * T
                np.testing.assert_allclose(
                    km[i, j, m], _kappa(2 + 3 + np.arange(3), alpha),
                    rtol=1e-12)
                assert float(kh[i, j, m]) == pytest.approx(_kappa(2, alpha),
                                                           rel=1e-12)


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_rotating_plant_is_affine_rank_one_in_g(user):
    """The factors do not depend on k_d: A(g) = A(0) + g u v' (the structure
    analysis.stability's D-decomposition uses), lifted cone with N = 3."""
    T = 1 / 300
    kw = dict(c=5.0, c_tau=0.3, force=2.0, servo_period=T, servo_delay=2 * T,
              sensor_period=3 * T, sensor_latency=3 * T)
    if user == "human":
        kw.update(human_gain=0.4, human_delay=4 * T)
    g = np.array([0.0, 0.5, 1.0, 3.0])
    A = plant_arrays("rcm", user, k_d=g / (1 + g), **kw).A
    dA = A[1:] - A[0]
    for i in range(3):
        np.testing.assert_allclose(dA[i] / g[i + 1], dA[0] / g[1], rtol=0,
                                   atol=1e-12)
        sv = np.linalg.svd(dA[i], compute_uv=False)
        assert sv[1] <= 1e-12 * sv[0]
