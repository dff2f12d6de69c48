"""Rigorous determinant / bilinear-form enclosures (analysis.verified_det) and
the tick family's bounded route (analysis.robust_ctrl._TickFamily._product_bounded).

References: mpmath determinants and inverses at 50 digits of the same float
matrices (exact to far below the bounds); the closed-form family of
analysis.robust_bnb (its own rounding bound) where no controller element is
active.
"""

import math

import mpmath as mp
import numpy as np
from _families import arm_mass_family_pair

from analysis import robust_ctrl, verified_det as vd
from analysis.stability import _design

EPS = np.finfo(float).eps


def _mp_det_inv(X):
    with mp.workdps(50):
        A = mp.matrix(X.tolist())
        return complex(mp.det(A)), A ** -1


def test_permutation_sign_against_determinants():
    rng = np.random.default_rng(0)
    perm = np.array([rng.permutation(7) for _ in range(40)])
    ref = np.array([np.linalg.det(np.eye(7)[p]) for p in perm])
    assert np.array_equal(vd._perm_sign(perm), np.round(ref))


def test_cancellation_heavy_points_contain_the_50_digit_value():
    # companion matrices with a root 1e-9 from the point s = 1 (det ~1e-10 of
    # entries ~1), scaled by powers of two: the enclosure holds the 50-digit
    # determinant at every one, while the two-evaluation estimate (16 |det X -
    # det X'| plus 8 (n + 1) eps |det|, X' the transpose: a second evaluation of
    # the same value) misses the error at some of them
    rng = np.random.default_rng(3)
    n, missed = 8, 0
    for _ in range(40):
        roots = np.concatenate([[1 - 1e-9 * rng.uniform(0.5, 2)], rng.uniform(-0.9, 0.9, n - 1)])
        c = np.poly(roots)
        M = np.zeros((n, n))
        M[0] = -c[1:]
        M[1:, :-1] = np.eye(n - 1)
        D = np.diag(2.0 ** rng.integers(-12, 12, n))
        M = np.linalg.solve(D, M @ D)
        X = (1.0 + 0j) * np.eye(n) - M
        true, inv = _mp_det_inv(X)
        d1, d2 = np.linalg.det(X), np.linalg.det(X.T)
        err = abs(true - d1)
        missed += err > 16 * abs(d1 - d2) + 8 * (n + 1) * EPS * abs(d1)
        W = np.zeros((1, 1, n), complex)
        W[0, 0, 0] = 1.0
        V = np.ones((1, n, 1), complex)
        det, rdet, Z, rZ, _ = vd.enclose(X[None], np.zeros((1, n, n)), W, V, np.zeros(V.shape))
        assert abs(true - det[0]) <= rdet[0]
        with mp.workdps(50):
            zt = complex(sum(inv[0, j] for j in range(n)))
        assert abs(zt - Z[0, 0, 0]) <= rZ[0, 0, 0]
    assert missed >= 1


def test_the_bound_is_attained_by_a_perturbation():
    # X diagonal, Y = X + g I inside |Y - X| <= g I: det Y - det X = g sum prod
    # and 1/(x_i + g) - 1/x_i to first order equal the bounds, so a bound 10x
    # smaller (the mutant) would miss the 50-digit values
    x = np.array([0.5, 0.8, 1.3, 2.0, 3.5])
    n, g = x.size, 1e-9
    X = np.diag(x).astype(complex)[None]
    G = (g * np.eye(n))[None]
    W = np.eye(n, dtype=complex)[None]
    V = np.eye(n, dtype=complex)[None]
    det, rdet, Z, rZ, _ = vd.enclose(X, G, W, V, np.zeros(V.shape))
    with mp.workdps(50):
        dY = mp.fprod([mp.mpf(float(v)) + mp.mpf(g) for v in x])
        zY = [1 / (mp.mpf(float(v)) + mp.mpf(g)) for v in x]
    miss = abs(complex(dY) - det[0])
    assert 0.5 * rdet[0] <= miss <= rdet[0]
    for i in range(n):
        mz = abs(complex(zY[i]) - Z[0, i, i])
        assert 0.5 * rZ[0, i, i] <= mz <= rZ[0, i, i]


def test_ball_products_contain_the_product():
    rng = np.random.default_rng(2)
    a = rng.normal(size=50) + 1j * rng.normal(size=50)
    b = rng.normal(size=50) + 1j * rng.normal(size=50)
    ra, rb = 1e-3 * np.abs(a), 1e-3 * np.abs(b)
    m, r = vd.bmul(a, ra, b, rb)
    # the worst corners of the two balls
    for sa in (1, -1, 1j, -1j):
        for sb in (1, -1, 1j, -1j):
            assert np.all(np.abs((a + sa * ra) * (b + sb * rb) - m) <= r)


def test_bounded_tick_route_contains_the_closed_form_family():
    # no controller element: the closed form's Chebyshev coefficients (an
    # independent route with its own rounding bound) lie within the bounded
    # route's allowance of the tick model's coefficients, term by term summed
    f1, f2 = arm_mass_family_pair()
    phi = 0.5 * math.pi / (1.0 + f2._st_tick.n_states) * 0.5
    a, b, ea, eb = f2._product_bounded(phi)
    Ca, Cb = a.real[:, ::-1], b.real[:, ::-1]
    K = f1.Ca.shape[-1]
    diff_a = np.abs(Ca[:, 1:K] - f1.Ca[:, 1:]).sum(axis=0)
    diff_b = np.abs(Cb[:, :K] - f1.Cb).sum(axis=0)
    assert np.all(diff_a <= ea[::-1][1:K] + f1.ea[1:])
    assert np.all(diff_b <= eb[::-1][:K] + f1.eb)
    assert ea.max() < 1e-8 and eb.max() < 1e-8


def _charpoly_50(A):
    """Ascending coefficients of det(z I - A) at 50 digits (Faddeev-LeVerrier)."""
    with mp.workdps(50):
        n = A.shape[0]
        Am = mp.matrix(A.tolist())
        M = mp.zeros(n, n)
        c = [mp.mpf(1)]
        for k in range(1, n + 1):
            M = Am * M + c[-1] * mp.eye(n)
            c.append(-sum((Am * M)[i, i] for i in range(n)) / k)
        return [complex(v) for v in c[::-1]]      # ascending: c_0 ... c_n = 1


def test_coupled_family_values_contain_the_50_digit_characteristic_polynomial():
    # analysis.coupled_bnb's node values (the coefficients of det(zI - A) from
    # verified determinants at n + 1 points and a bounded DFT) against
    # Faddeev-LeVerrier at 50 digits; badly scaled matrices with roots near the
    # circle (a cancellation-heavy inverse DFT: coefficients ~1e-6 of the values)
    from analysis.coupled_bnb import _CoupledFamily

    rng = np.random.default_rng(11)
    A = []
    for _ in range(6):
        T = rng.normal(size=(6, 6))
        lam = np.diag(rng.uniform(0.9, 0.999, 6) * rng.choice([-1, 1], 6))
        D = np.diag(2.0 ** rng.integers(-10, 10, 6))
        A.append(D @ T @ lam @ np.linalg.inv(T) @ np.linalg.inv(D))
    A = np.array(A)
    c, err = _CoupledFamily._values(A, 0.25 * math.pi / 7)
    for Ai, ci, ei in zip(A, c, err):
        ref = np.array(_charpoly_50(Ai))
        assert np.all(np.abs(ci - ref) <= ei)
        assert ei.max() < 1e-9 * max(1.0, np.abs(ref).max())


def test_tick_family_contains_the_50_digit_polynomials_of_its_matrices():
    # the 4-state pure-mass tick loop with a 10 Hz filter (tick rate: p = a + g
    # b with a = det(zI - M) and a + b = det(zI - M - s_e b c'), determinant
    # lemma): at the box's two ends (u = -1: M_0; u = +1: M_0 + u f'), the
    # family's coefficients within its allowance of Faddeev-LeVerrier at 50
    # digits of those float matrices
    T = 1 / 300
    kw = dict(sensor_period=T, sensor_latency=0.0, servo_delay=0.0, human_delay=0.0,
              human_gain=0.0, force_filter_hz=10.0)
    d = _design("path", "human", kw, func="test", exclude=("k_d",))
    box = {"arm_mass": (0.05, 1.5)}
    f = robust_ctrl._TickFamily("path", "human", d, ("arm_mass",), box)
    assert f._st_tick.sensor_ticks == 1 and f.K == f.K_full
    M0, b0 = f._refs[0]
    uvec, (f1,) = f._rank1
    for u_, M in ((-1.0, M0), (1.0, M0 + np.outer(uvec, f1))):
        a, b = f.at(np.array([[u_]]))
        ref_a = np.array(_charpoly_50(M)).real[::-1]                       # descending
        ref_ab = np.array(_charpoly_50(M + f._s_e * np.outer(b0[0], f._c))).real[::-1]
        assert np.all(np.abs(a[0] - ref_a) <= f.ea)
        assert np.all(np.abs(b[0] - (ref_ab - ref_a)) <= f.eb + 1e-30)
