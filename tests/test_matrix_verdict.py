"""Power and Stein certificates of stacked matrices (analysis.matrix_verdict)
and the eigenvalue route's verdicts they prove (analysis.spectral, gain maps).

References, none produced by the code under test: closed-form eigenvalues
(rotations scaled by r, Jordan blocks), exact rational arithmetic
(fractions.Fraction) of the stored floating-point matrices, 60-digit mpmath
eigenvalues, and the exact stable k_d sets of analysis.stability
(D-decomposition) for a map with a force filter.
"""

from fractions import Fraction

import mpmath
import numpy as np
import pytest

from analysis import matrix_verdict as mv
from analysis.matrix_verdict import matrix_verdicts


def _rot(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _blocks(rs, thetas):
    """Block-diagonal rotations r_k R(theta_k): eigenvalues r_k e^{+-i theta_k}."""
    n = 2 * len(rs)
    A = np.zeros((n, n))
    for k, (r, t) in enumerate(zip(rs, thetas)):
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = r * _rot(t)
    return A


def test_scaled_rotations_proved_on_the_side_of_their_closed_form_radius():
    # rho = max r_k exactly (rotation blocks: orthogonal eigenbasis within
    # each block); the stored r R(theta) is within 1e-16 of it
    q, _ = np.linalg.qr(np.random.default_rng(3).standard_normal((6, 6)))
    cases = [(r, 1) for r in (0.5, 1 - 1e-3, 1 - 1e-6, 1 - 1e-9)] + \
        [(r, 0) for r in (2.0, 1 + 1e-3, 1 + 1e-6, 1 + 1e-9)]
    A = np.array([_blocks([r, 0.7 * r, 0.3], [1.0, 2.0, 0.1]) for r, _ in cases])
    # and the same after an orthogonal change of basis (a full matrix)
    Aq = np.einsum("ij,mjk,lk->mil", q, A, q)
    for stack in (A, Aq):
        st, pr = matrix_verdicts(stack)
        assert st.tolist() == [bool(s) for _, s in cases]
        assert pr.all()


@pytest.mark.parametrize("r", [1 - 1e-12, 1 + 1e-12, 1.0])
def test_rotations_within_rounding_of_the_circle_are_not_proved(r):
    q, _ = np.linalg.qr(np.random.default_rng(4).standard_normal((4, 4)))
    A = _blocks([r, 0.5], [1.0, 0.3])
    _, pr = matrix_verdicts(np.stack([A, q @ A @ q.T]))
    assert not pr.any()


@pytest.mark.parametrize("lam", [1 - 1e-9, 1 + 1e-9, 0.999])
def test_jordan_blocks_fail_rather_than_lie(lam):
    # J = lam I + N (n = 4): the exact radius is fl(lam), the stored
    # diagonal (a triangular matrix: a closed form), but eigenvalues of the
    # stored J scatter by ~u^(1/4) = 1e-4 about it, so numpy puts some on
    # the other side of 1; the eigenbasis is singular: the Stein certificate
    # must not prove either side
    J = lam * np.eye(4) + np.eye(4, k=1)
    st, pr = mv._stein_verdicts(J[None], mv.MATRIX_ETA)
    assert not pr[0]
    # the power certificate needs no eigenbasis: what it proves is the exact
    # side (every A' of the allowance is triangular with diagonal
    # lam (1 +- 1e-11)); measured: 0.999 and 1 + 1e-9 proved, 1 - 1e-9 not
    st, pr = matrix_verdicts(J[None])
    assert pr[0] == (lam != 1 - 1e-9)
    assert not pr[0] or st[0] == (lam < 1)
    # a small Jordan block far from the circle: whatever is proved is true
    st, pr = mv._stein_verdicts((0.5 * np.eye(3) + np.eye(3, k=1))[None], mv.MATRIX_ETA)
    assert not pr[0] or st[0]


def test_random_matrices_near_the_circle_against_mpmath():
    # 5 x 5 matrices scaled to rho = 1 +/- 10^-k; mpmath's 60-digit
    # eigenvalues of the stored matrices are the reference
    rng = np.random.default_rng(11)
    A, ref = [], []
    mpmath.mp.dps = 60
    for i in range(24):
        B = rng.standard_normal((5, 5))
        rho0 = np.max(np.abs(np.linalg.eigvals(B)))
        t = 10.0 ** -(2 + i % 8) * (1 if i % 2 else -1)
        B = B * ((1 + t) / rho0)
        ev = mpmath.eig(mpmath.matrix(B.tolist()), left=False, right=False)
        ref.append(max(abs(e) for e in ev) < 1)
        A.append(B)
    st, pr = matrix_verdicts(np.array(A))
    assert np.all(st[pr] == np.array(ref)[pr])
    assert pr.sum() >= 12  # |rho - 1| >= 1e-6 at least: measured 16 of 24


def _exact(M):
    return [[Fraction(float(v)) for v in row] for row in M]


def _exact_stein(A, P):
    n = len(A)
    PA = [[sum(P[i][k] * A[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    return [[P[i][j] - sum(A[k][i] * PA[k][j] for k in range(n)) for j in range(n)]
            for i in range(n)]


@pytest.mark.parametrize("eta", [0.0, mv.MATRIX_ETA])
def test_the_stein_error_bound_covers_exact_arithmetic(eta):
    # ||S - (P - A'^T P A')||_2 <= e for the stored A, P and A' = A + dA with
    # |dA| = eta |A| (signs at random), M' in exact rational arithmetic;
    # cancellation makes the rounding visible (M ~ 1e-3 of P); dropping the
    # rounding term R or the eta term breaks it
    rng = np.random.default_rng(7)
    n = 4
    for _ in range(6):
        A = rng.standard_normal((n, n))
        A *= 0.999 / np.max(np.abs(np.linalg.eigvals(A)))
        P, _, _, ok = mv._candidates(A[None])
        assert ok[0]
        S, e = mv._stein_margin(A[None], P, eta)
        dA = eta * np.abs(A) * rng.choice([-1.0, 1.0], size=A.shape)
        # A + dA exactly; dA times 1 - 4u keeps |dA| <= eta |A| despite its
        # own rounding
        shrink = 1 - Fraction(4, 2 ** 53)
        Ax = [[Fraction(float(a)) + Fraction(float(d)) * shrink for a, d in zip(ra, rd)]
              for ra, rd in zip(A, dA)]
        Mx = _exact_stein(Ax, _exact(P[0]))
        D = np.array([[float(Fraction(float(S[0][i][j])) - Mx[i][j]) for j in range(n)]
                      for i in range(n)])
        err = np.linalg.norm(D, 2)
        assert err <= e[0]
        assert err > 0.02 * e[0] or eta == 0.0  # not vacuous where dA dominates
        if eta == 0.0:
            assert err > 1e-4 * e[0]  # rounding visible: the bound is not loose by 1e4


#: A positive semidefinite 4 x 4 matrix X X^T (X 4 x 3, seed 5) as stored in
#: float64: its exact smallest eigenvalue is -4.5e-17 (60-digit mpmath), yet
#: floating-point Cholesky runs to completion on it.
_NOT_PD = np.array([float.fromhex(h) for h in (
    "0x1.3ab6d22fd34e0p+1", "-0x1.de7369913ee18p+0", "0x1.4beb1fd3aa73dp+0",
    "-0x1.5dacae9f7d77dp+0", "-0x1.de7369913ee18p+0", "0x1.7abab4e21ae4ep+0",
    "-0x1.0ab0f6653d4cdp+0", "0x1.b94c5cab4eb46p-1", "0x1.4beb1fd3aa73dp+0",
    "-0x1.0ab0f6653d4cdp+0", "0x1.7b5f137b9541dp+0", "-0x1.053e8f3f6a49ep+1",
    "-0x1.5dacae9f7d77dp+0", "0x1.b94c5cab4eb46p-1", "-0x1.053e8f3f6a49ep+1",
    "0x1.112734f40a786p+2")]).reshape(4, 4)


def _mp_min_eig(H):
    mpmath.mp.dps = 60
    return min(mpmath.eigsy(mpmath.matrix(H.tolist()), eigvals_only=True))


def test_cholesky_alone_accepts_a_matrix_that_is_not_positive_definite():
    lmin = _mp_min_eig(_NOT_PD)
    assert lmin < 0
    np.linalg.cholesky(_NOT_PD)  # does not raise: the unshifted test would accept
    assert mv._cholesky_ok(_NOT_PD[None])[0]
    # Rump's shifted test: mu is a lower bound of the smallest eigenvalue for
    # any shift c, so it never proves this matrix positive definite
    for c in (0.0, 1e-16, 1e-15, 1e-14, 1e-12):
        mu = mv._pd_margin(_NOT_PD[None], np.array([c]))[0]
        assert mu <= lmin and not mu > 0


def test_shifted_cholesky_margin_is_a_lower_bound_of_the_smallest_eigenvalue():
    rng = np.random.default_rng(2)
    for n in (3, 6):
        X = rng.standard_normal((n, n))
        H = X @ X.T + 1e-3 * np.eye(n)
        H = 0.5 * (H + H.T)
        lmin = _mp_min_eig(H)
        for frac in (0.0, 0.5, 0.9, 0.999, 1.001, 2.0):
            mu = mv._pd_margin(H[None], np.array([frac * float(lmin)]))[0]
            assert mu <= lmin
            if frac <= 0.9:  # the bound is not vacuous where the shift fits
                assert mu > 0.5 * frac * float(lmin) or frac == 0.0


def test_matrix_verdicts_rejects_bad_input():
    with pytest.raises(ValueError, match="A: expected a real array"):
        matrix_verdicts(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="A: expected a real array"):
        matrix_verdicts(np.eye(2) * 1j)
    with pytest.raises(ValueError, match="eta=-1"):
        matrix_verdicts(np.eye(2), eta=-1)
    st, pr = matrix_verdicts(np.full((1, 2, 2), np.nan))
    assert not pr.any()
    st, pr = matrix_verdicts(np.zeros((3, 0, 0)))
    assert st.all() and pr.all()


_ARM = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0, lever_arm=0.1)


@pytest.fixture(scope="module")
def filter_map():
    from analysis.gainmap import gain_map

    return gain_map("rcm", "human", x=("force_filter_hz", 2.0, 30.0, 4),
                    y=("k_d", 0.05, 0.999, 6), y_spacing="logit", **_ARM)


def test_force_filter_map_is_proved_and_agrees_with_the_exact_sets(filter_map):
    # the controller element has no closed form: eigenvalue radii, verdicts
    # proved by the Stein certificates; the reference is the exact stable
    # k_d set of analysis.stability at each filter cut-off (the boundary)
    m = filter_map
    assert m.n_not_proved == 0 and m.paper_point_proved
    assert "Stein certificate" in m.method
    assert np.all(m.stable == (m.spectral_radius < 1.0))
    for j, (xv, pieces) in enumerate(m.boundary):
        assert xv == m.x[j]
        for i, kd in enumerate(m.y):
            inside = any(lo < kd < hi for lo, hi in pieces)
            near = any(min(abs(kd - lo), abs(kd - hi)) < 1e-6 for lo, hi in pieces)
            assert near or bool(m.stable[i, j]) == inside, (m.x[j], kd)
    assert 0 < np.count_nonzero(m.stable) < m.stable.size


def test_the_power_certificate_alone_proves_the_force_filter_cells(filter_map):
    # the same 24 cells (the closed-loop matrices of the map's grid): the
    # power certificate proves every one (the Stein certificate is the
    # fallback, not the route), each on the side of the map's verdict,
    # which the test above checks against analysis.stability's exact sets
    from analysis.spectral import _plant_arrays
    from models.params import paper_design

    m = filter_map
    kw = {k: v for k, v in paper_design("rcm", "human").items() if k != "k_d"}
    F, KD = np.meshgrid(m.x, m.y)
    pa = _plant_arrays("rcm", "human", k_d=KD.ravel(), force_filter_hz=F.ravel(),
                       **{**kw, **_ARM})
    A = np.asarray(pa.A).reshape(-1, *pa.A.shape[-2:])
    with np.errstate(all="ignore"):
        st, pr = mv._power_verdicts(A, mv.MATRIX_ETA)
    assert pr.all()
    assert st.tolist() == m.stable.ravel().tolist()


def test_eigvals_route_verdict_and_note():
    from analysis.spectral import loop_spectral_radius

    rho, _, v = loop_spectral_radius("path", "perfect", method="eigvals",
                                     k_d=[0.0, 0.1, 0.9], verdict=True)
    # k_d = 0: the root at z = 1 exactly (no error feedback): not provable by
    # a strict Lyapunov inequality; 0.1 stable, 0.9 unstable (the exact set
    # of the paper's path/perfect loop is (0, 0.19...))
    assert v.proved.tolist() == [False, True, True]
    assert v.stable.tolist()[1:] == [True, False]
    assert v.n_stein == 2 and not v.radius_certified.any()
    assert "1 of 3 points not proved" in v.note and "Stein certificate" in v.note


#: X X^T (X 4 x 3, seed 32) as stored: exact smallest eigenvalue +2.8e-18
#: (60-digit mpmath), positive definite; x, its floating-point null vector,
#: gives a negative floating-point x^T P x (-6.8e-17).
_PD_TINY = np.array([float.fromhex(h) for h in (
    "0x1.644c9ee18718ep+0", "0x1.34e13fe9c5fbep-3", "0x1.efd925fcdcac9p+0",
    "-0x1.6fdecd30787cep+0", "0x1.34e13fe9c5fbep-3", "0x1.0c9439834b905p+2",
    "0x1.242ebb067e283p+2", "-0x1.d336cfb24eabdp-1", "0x1.efd925fcdcac9p+0",
    "0x1.242ebb067e283p+2", "0x1.d41e5c0f40872p+2", "-0x1.63a63879fbffep+1",
    "-0x1.6fdecd30787cep+0", "-0x1.d336cfb24eabdp-1", "-0x1.63a63879fbffep+1",
    "0x1.9f3349f86abd2p+0")]).reshape(4, 4)
_NULL = np.array([float.fromhex(h) for h in (
    "0x1.7c4c9b1f61873p-1", "0x1.90e0cf87fc944p-3", "-0x1.3d203f0db2bf0p-4",
    "0x1.456cafab8574ap-1")])


def test_a_negative_direction_needs_its_rounding_bound():
    assert _mp_min_eig(_PD_TINY) > 0  # no x has x^T P x < 0
    q, bound = mv._quadratic(_PD_TINY[None], _NULL[None])
    assert q[0] < 0 < q[0] + bound[0]  # the floating-point value alone would "prove" one
    V = np.eye(4, dtype=complex)
    V[:, 0] = _NULL
    lam = np.array([2.0, 0.1, 0.1, 0.1], dtype=complex)
    assert not mv._negative_direction(_PD_TINY[None], lam[None], V[None])[0]
    # a true negative direction is found: P = diag(1, 1, 1, -1e-3)
    Pn = np.diag([1.0, 1.0, 1.0, -1e-3])
    V[:, 0] = [0.0, 0.0, 0.0, 1.0]
    assert mv._negative_direction(Pn[None], lam[None], V[None])[0]


def test_a_stable_verdict_needs_p_positive_definite(monkeypatch):
    # eigenvalues on the wrong side: A = [[2]] with a candidate P = [[-1]]
    # (M = P - A^T P A = 3 > 0) and eigenvalues faked at 0.5; the theorem
    # gives rho > 1 (x^T P x < 0), so "stable" must not be proved
    def fake(A):
        m = A.shape[0]
        return (-np.ones((m, 1, 1)), np.full((m, 1), 0.5 + 0j), np.ones((m, 1, 1), complex),
                np.ones(m, dtype=bool))

    monkeypatch.setattr(mv, "_candidates", fake)
    st, pr = mv._stein_verdicts(np.full((1, 1, 1), 2.0), mv.MATRIX_ETA)
    assert st[0] and not pr[0]
    # the power certificate (tried first) proves the true side
    st, pr = matrix_verdicts(np.full((1, 1, 1), 2.0))
    assert pr[0] and not st[0]


def test_balancing_is_an_exact_power_of_two_similarity():
    # column 0 is scaled by 2^-60 (clipped): its entry 1e-300 would become
    # subnormal and lose bits, so that cell keeps its matrix; a plain badly
    # scaled matrix is balanced by powers of 2 (exact ratios, checked in
    # rational arithmetic: B_ij / A_ij = t_j / t_i)
    A = np.array([[[0.5, 1e-20, 0.0], [1e20, 0.5, 0.0], [1.2345678901234567e-300, 0.0, 0.5]],
                  [[0.5, 1e-6, 0.0], [1e6, 0.5, 1.0], [0.3, 0.0, 0.5]]])
    B = mv._balance(A)
    for a, b in zip(A, B):
        r = {(i, j): Fraction(float(b[i, j])) / Fraction(float(a[i, j]))
             for i in range(3) for j in range(3) if a[i, j] != 0}
        t = [Fraction(1), None, None]
        for _ in range(3):
            for (i, j), v in r.items():
                if t[i] is not None and t[j] is None:
                    t[j] = v * t[i]
                elif t[j] is not None and t[i] is None:
                    t[i] = t[j] / v
        assert all(v == t[j] / t[i] for (i, j), v in r.items())
        assert all(x.numerator & (x.numerator - 1) == 0 and
                   x.denominator & (x.denominator - 1) == 0 for x in t)
    assert not np.array_equal(B[1], A[1])  # the second one was balanced


# ---------------------------------------------------------------------------
# The power certificate (Theorem P of analysis.matrix_verdict)

def _mm(A, B):
    n = len(A)
    return [[sum(A[i][l] * B[l][k] for l in range(n)) for k in range(n)] for i in range(n)]


@pytest.mark.parametrize("case", ["signed", "tiny", "up", "down"])
def test_the_power_error_bound_covers_exact_arithmetic(case):
    # |A'^(2^j) - Y_j| <= E_j entrywise for j = 1..4, A'^(2^j) in exact
    # rational arithmetic.  "signed": random signs, eta = 0 (the rounding
    # term alone; cancellation in X X); "tiny": the same scaled by 1e-25, so
    # that the float32 bound's products underflow (its absolute term t
    # carries it: dropping t breaks it); "up"/"down": a positive A with
    # A' = A (1 +- eta), eta = 1e-3, where the bound is exact to first and
    # second order (E_j = ((1 + eta)^(2^j) - 1) A^(2^j) up to rounding), so
    # dropping |X| E, E |X|, E E or the eta start breaks it; the trace's
    # lower bound is checked against the exact |tr A'^k|
    rng = np.random.default_rng(5)
    n = 4
    for _ in range(2):
        if case in ("signed", "tiny"):
            A, eta, sign = rng.standard_normal((n, n)), 0.0, 0
        else:
            A, eta, sign = rng.uniform(0.1, 1.0, (n, n)), 1e-3, (1 if case == "up" else -1)
        A /= np.max(np.abs(np.linalg.eigvals(A)))
        if case == "tiny":
            A *= 1e-25
        Px = [[Fraction(float(a)) * (1 + sign * Fraction(eta)) for a in row] for row in A]
        X, aX = A[None], np.abs(A)[None]
        E = mv._up32(aX * eta)
        for j in range(4):
            Y, E = mv._power_step(X, aX, E)
            Px = _mm(Px, Px)
            err = np.array([[abs(float(Fraction(float(Y[0, i, k])) - Px[i][k]))
                             for k in range(n)] for i in range(n)])
            ratio = err / E[0].astype(float)
            assert np.all(ratio <= 1.0), (j, ratio.max())
            if case == "signed":  # the rounding visible: the bound not loose by 1e3
                assert ratio.max() > 1e-3
            elif case == "tiny":  # the floor (~1e-35) dominates the 1e-66 errors
                assert np.all(E[0] < 1e-33)
            else:  # tight (measured 0.985-1 - 1.3e-6)
                assert ratio.min() > 0.98
            trx = abs(sum(Px[i][i] for i in range(n)))
            assert mv._trace_low(Y, E)[0] <= trx
            X, aX = Y, np.abs(Y)


def test_the_collatz_bound_is_above_the_perron_root():
    # rho(|Y| + E) at 40 digits (mpmath) of the float32 E and float64 |Y|
    # (one reducible row): every bound is above it; the first (two steps
    # from w = 1) is below the infinity norm; warm-started calls (as from
    # level to level) do not loosen it and approach it (within 2 % after 8)
    rng = np.random.default_rng(8)
    mpmath.mp.dps = 40
    for n in (3, 7):
        aY = np.abs(rng.standard_normal((4, n, n)))
        aY[:, 0, 1:] = 0.0
        E = (rng.uniform(0, 1e-3, (4, n, n))).astype(np.float32)
        b, w = mv._collatz(aY, E, np.ones((4, n, 1), np.float32))
        bs = [b]
        for _ in range(8):
            b, w = mv._collatz(aY, E, w)
            assert np.all(w > 0)
            bs.append(b)
        bs = np.array(bs)
        assert np.all(bs[1:] <= bs[:-1] * (1 + 1e-12))
        for i in range(4):
            N = mpmath.matrix(aY[i].tolist()) + mpmath.matrix(E[i].astype(float).tolist())
            rho = max(abs(e) for e in mpmath.eig(N, left=False, right=False))
            assert np.all(bs[:, i] >= rho)
            assert bs[0, i] <= np.max(np.sum(aY[i] + E[i], axis=1)) * (1 + 1e-12)
            assert bs[-1, i] <= 1.02 * float(rho)


def _basis(n, cond, rng):
    # a well-defined non-orthogonal basis: Q1 diag(s) Q2, s from 1 to 1/cond
    q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return q1 @ np.diag(np.geomspace(1.0, 1.0 / cond, n)) @ q2


def test_power_certificate_against_known_spectra_and_mpmath():
    # (1) rotations r R(theta) and real eigenvalues in a basis T of condition
    # number 10 (non-normal): the radius is r up to the rounding of
    # T B T^-1 (~1e-14, far below |r - 1| >= 1e-3).  At condition number 100
    # the entrywise error bound compounds the transient (|X| E + E |X|
    # grows by ~2 ||X_j|| a squaring while ||A^k|| ~ 100 r^k): measured, 4
    # of the 8 are left, and matrix_verdicts proves them by the Stein
    # certificate.  (2) random 6 x 6 matrices scaled to rho = 1 +- 10^-k
    # (k = 1..4), the reference 50-digit mpmath eigenvalues of the stored
    # matrices
    rs = [0.3, 0.9, 0.99, 0.999, 1.001, 1.01, 1.1, 3.0]
    B = [np.zeros((6, 6)) for _ in rs]
    for b, r in zip(B, rs):
        b[:4, :4] = _blocks([r, 0.8 * r], [0.9, 2.5])
        b[4:, 4:] = np.diag([-0.95 * r, 0.2])
    for cond in (10.0, 100.0):
        T = _basis(6, cond, np.random.default_rng(21))
        Ti = np.linalg.inv(T)
        A = np.array([T @ b @ Ti for b in B])
        with np.errstate(all="ignore"):  # unstable powers overflow after their proof
            st, pr = mv._power_verdicts(A, mv.MATRIX_ETA)
        assert np.all(st[pr] == (np.array(rs) < 1)[pr])
        assert pr.sum() == (8 if cond == 10.0 else 4)
        st, pr = matrix_verdicts(A)
        assert pr.all() and st.tolist() == [r < 1 for r in rs]
    rng = np.random.default_rng(21)
    mpmath.mp.dps = 50
    A, ref = [], []
    for i in range(16):
        M = rng.standard_normal((6, 6))
        t = 10.0 ** -(1 + i % 4) * (1 if i % 2 else -1)
        M *= (1 + t) / np.max(np.abs(np.linalg.eigvals(M)))
        ev = mpmath.eig(mpmath.matrix(M.tolist()), left=False, right=False)
        ref.append(max(abs(e) for e in ev) < 1)
        A.append(M)
    with np.errstate(all="ignore"):
        st, pr = mv._power_verdicts(np.array(A), mv.MATRIX_ETA)
    assert np.all(st[pr] == np.array(ref)[pr])
    assert pr.sum() >= 14  # measured: all 16 (|rho - 1| down to 1e-4)


def test_power_certificate_covers_the_whole_allowance():
    # a positive A (Perron root rho(A) = 1 -+ 1e-4, 40-digit mpmath): over
    # the entrywise box |dA| <= eta |A| the largest radius is
    # (1 + eta) rho(A) and the smallest (1 - eta) rho(A) (Perron
    # monotonicity), so with eta = 1e-3 the box holds matrices on both
    # sides and no side may be proved; with eta = 1e-5 the side is proved
    rng = np.random.default_rng(13)
    mpmath.mp.dps = 40
    A = rng.uniform(0.2, 1.0, (2, 5, 5))
    for M, s in zip(A, (-1, 1)):
        M *= (1 + s * 1e-4) / np.max(np.abs(np.linalg.eigvals(M)))
        rho = max(abs(e) for e in mpmath.eig(mpmath.matrix(M.tolist()), left=False,
                                              right=False))
        assert abs(rho - (1 + s * 1e-4)) < 1e-12
    with np.errstate(all="ignore"):
        st, pr = mv._power_verdicts(A, 1e-3)
        assert not pr.any()
        st, pr = mv._power_verdicts(A, 1e-5)
    assert pr.all() and st.tolist() == [True, False]
