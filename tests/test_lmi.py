"""Tests of analysis.lmi: robust Lyapunov certificates over parameter boxes.

Reference values come from closed forms (scalar systems, the k_d boundary
of the perfect user without delays), from independent certificates checked
here with numpy (a dual Farkas certificate of non-existence of a common
quadratic Lyapunov function, a joint-spectral-radius bound from products),
and from analysis.stable_kd_intervals (the exact frozen-parameter bound).
"""

import itertools
import math

import numpy as np
import pytest
from _once import once

from analysis import lmi
from analysis.lmi import (
    bernstein_polytope,
    certified_kd_max,
    certify_box,
    check_lyapunov,
    common_lyapunov,
    plant_polytope,
    poly_lyapunov,
)

cvxpy = pytest.importorskip("cvxpy")

FORMULATIONS = [common_lyapunov, poly_lyapunov]

# A pair of Schur-stable matrices with no common quadratic Lyapunov function
# that is nevertheless stable under arbitrary switching (found by a random
# search over quarter-integer 2x2 matrices; both facts are proved below by
# independent certificates).
A1_NOCQLF = np.array([[0.75, 1.0], [0.0, 0.5]])
A2_NOCQLF = np.array([[-0.75, -0.25], [1.0, 0.0]])


def _independent_check(vertices, P, pairs):
    """Numpy check written out here, independent of check_lyapunov."""
    P = np.asarray(P, dtype=float)
    Ps = P[None] if P.ndim == 2 else P
    Ps = 0.5 * (Ps + np.swapaxes(Ps, 1, 2))
    assert np.all(np.linalg.eigvalsh(Ps)[:, 0] > 0)
    for i, a, b in pairs:
        A = np.asarray(vertices[i], dtype=float)
        M = A.T @ Ps[b] @ A - Ps[a]
        M = 0.5 * (M + M.T)
        assert np.linalg.eigvalsh(M)[-1] < 0


def _pairs(n, poly):
    if poly:
        return [(i, i, j) for i in range(n) for j in range(n)]
    return [(i, 0, 0) for i in range(n)]


# --------------------------------------------------------------------------
# known answers on small matrices
# --------------------------------------------------------------------------
@pytest.mark.parametrize("solve", FORMULATIONS)
def test_stable_scalar_polytope_certified(solve):
    # conv{0.5, -0.9} = [-0.9, 0.5]: every element has |a| < 1
    vertices = [np.array([[0.5]]), np.array([[-0.9]])]
    cert = solve(vertices)
    assert cert.status == "certified" and cert.certified
    _independent_check(vertices, cert.P, _pairs(2, solve is poly_lyapunov))
    # a Lyapunov function cannot contract faster than the slowest vertex
    assert 0.9 - 1e-12 <= cert.contraction < 1.0


@pytest.mark.parametrize("solve", FORMULATIONS)
def test_stable_2x2_polytope_certified(solve):
    # A and A': P = I works since ||A||_2 = (1 + sqrt 5)/4 < 1 (closed form)
    A = np.array([[0.5, 0.5], [0.0, 0.5]])
    assert np.linalg.norm(A, 2) == pytest.approx((1 + math.sqrt(5)) / 4)
    cert = solve([A, A.T])
    assert cert.status == "certified"
    _independent_check([A, A.T], cert.P, _pairs(2, solve is poly_lyapunov))
    assert cert.check.ok and cert.check.max_eig_lyapunov < 0


@pytest.mark.parametrize("solve", FORMULATIONS)
@pytest.mark.parametrize("solver", ["CLARABEL", "SCS"])
def test_unstable_vertex_never_certified(solve, solver):
    # spectral radius 1.05 > 1 at one vertex
    bad = np.array([[0.5, 2.0], [0.0, 1.05]])
    cert = solve([np.diag([0.3, 0.2]), bad], solver=solver)
    assert cert.status == "infeasible" and not cert.certified
    assert cert.vertex_spectral_radius == pytest.approx(1.05)


@pytest.mark.parametrize("solve", FORMULATIONS)
@pytest.mark.parametrize("solver", ["CLARABEL", "SCS"])
def test_unstable_hull_with_nilpotent_vertices_never_certified(solve, solver):
    # both vertices are nilpotent (spectral radius 0: the eigenvalue
    # pre-check passes and the SDP runs), but the midpoint [[0, 1.5],
    # [1.5, 0]] has eigenvalues +-1.5 and A1 A2 = diag(9, 0): unstable
    # under switching and in the hull
    A1 = np.array([[0.0, 3.0], [0.0, 0.0]])
    A2 = A1.T
    mid = np.linalg.eigvals(0.5 * (A1 + A2))
    assert np.max(np.abs(mid)) == pytest.approx(1.5)
    cert = solve([A1, A2], solver=solver)
    assert cert.status in ("infeasible", "unverified")
    assert cert.solver == solver


def test_pair_without_common_quadratic_function():
    A1, A2 = A1_NOCQLF, A2_NOCQLF
    assert max(np.max(np.abs(np.linalg.eigvals(A))) for A in (A1, A2)) < 1
    # Farkas/dual certificate that no common P exists: Z1, Z2 >= 0 with
    # sum_i (A_i Z_i A_i' - Z_i) > 0.  For any P > 0 that would give
    # 0 < tr(P S) = sum_i tr(Z_i (A_i' P A_i - P)) <= 0 if A_i'PA_i < P.
    # (Exact dyadic rationals; found once with cvxpy, checked here.)
    Z1 = np.array([[1.0, 2.0], [2.0, 11.0]]) / 32
    Z2 = np.array([[16.0, -6.0], [-6.0, 3.0]]) / 32
    S = A1 @ Z1 @ A1.T - Z1 + A2 @ Z2 @ A2.T - Z2
    assert np.linalg.eigvalsh(Z1)[0] > 0 and np.linalg.eigvalsh(Z2)[0] > 0
    assert np.linalg.eigvalsh(S)[0] > 0.1
    cert = common_lyapunov([A1, A2])
    assert not cert.certified


def test_poly_quadratic_certifies_the_pair_common_p_cannot():
    A1, A2 = A1_NOCQLF, A2_NOCQLF
    # independent proof of stability under arbitrary switching: every
    # product of length 17 has 2-norm < 1 (all 2^17 of them), so the joint
    # spectral radius (which is also that of the convex hull) is < 1
    M = np.eye(2)[None]
    for _ in range(17):
        M = np.concatenate([A1 @ M, A2 @ M])
    assert np.max(np.linalg.norm(M, 2, axis=(1, 2))) < 0.95
    cert = poly_lyapunov([A1, A2])
    assert cert.status == "certified"
    assert cert.P.shape == (2, 2, 2)
    _independent_check([A1, A2], cert.P, _pairs(2, True))


# --------------------------------------------------------------------------
# the "unverified" paths
# --------------------------------------------------------------------------
def test_solver_error_is_unverified(monkeypatch):
    def boom(self, *args, **kwargs):
        raise cvxpy.SolverError("Solver 'CLARABEL' failed (test)")

    monkeypatch.setattr(cvxpy.Problem, "solve", boom)
    for solve in FORMULATIONS:
        cert = solve([np.array([[0.5]])])
        assert cert.status == "unverified" and not cert.certified
        assert "SolverError" in cert.solver_status


def _fake_solve(status, value):
    def fake(self, *args, **kwargs):
        for var in self.variables():
            if var.ndim == 2:
                var.value = value
        self._status = status
        return 0.0

    return fake


def test_inaccurate_status_is_unverified_even_with_a_valid_point(monkeypatch):
    A = np.array([[0.5]])
    monkeypatch.setattr(cvxpy.Problem, "solve",
                        _fake_solve("optimal_inaccurate", np.array([[2.0]])))
    cert = common_lyapunov([A])
    assert cert.check.ok  # the point itself is fine: 0.25*2 - 2 < 0
    assert cert.status == "unverified"
    # every normalisation was tried (trace, strictness, then feasibility
    # at half the strictness of the inaccurate points), all "inaccurate"
    assert cert.solver_status.count("optimal_inaccurate") == 3
    assert "feasibility" in cert.solver_status


def test_feasibility_fallback_after_two_inaccurate_solves(monkeypatch):
    # the first two normalisations report "inaccurate" (with a valid point,
    # as Clarabel does on near-marginal tick-level models); the third, a
    # feasibility problem at half their strictness, runs the real solver
    real = cvxpy.Problem.solve
    fake = _fake_solve("optimal_inaccurate", np.array([[2.0]]))
    calls = []

    def solve(self, *args, **kwargs):
        calls.append(1)
        if len(calls) <= 2:
            return fake(self, *args, **kwargs)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(cvxpy.Problem, "solve", solve)
    A = [np.array([[0.5]])]
    cert = common_lyapunov(A)
    assert len(calls) == 3
    assert cert.status == "certified"
    # strictness of P = 2 at unit trace: -(0.25 * 2 - 2) / 2 = 0.75
    assert "feasibility at 0.375: optimal" in cert.solver_status
    _independent_check(A, cert.P, _pairs(1, False))


def test_point_failing_numpy_check_is_unverified(monkeypatch):
    # stable (spectral radius 0.5) but ||A||_2 > 1: P = I is no certificate
    A = np.array([[0.5, 4.0], [0.0, 0.5]])
    monkeypatch.setattr(cvxpy.Problem, "solve",
                        _fake_solve("optimal", np.eye(2)))
    cert = common_lyapunov([A])
    assert cert.solver_status.startswith("optimal")
    assert not cert.check.ok
    assert cert.status == "unverified"


def test_perturbed_certificate_fails_check():
    A = np.array([[0.5, 4.0], [0.0, 0.5]])
    cert = common_lyapunov([A])
    assert cert.certified
    assert check_lyapunov([A], cert.P).ok
    # push P towards a non-certificate: subtract most of its (1,1) entry
    bad = cert.P.copy()
    bad[1, 1] = cert.P[1, 0] ** 2 / cert.P[0, 0] * 0.5  # P no longer > 0
    assert not check_lyapunov([A], bad).ok
    assert not check_lyapunov([A], np.eye(2)).ok  # A'A - I has eig > 0
    assert not check_lyapunov([A], np.full((2, 2), np.nan)).ok


@pytest.mark.parametrize("scale", [0.84, 0.8458, 0.84586, 0.846])
def test_scs_certified_only_with_a_valid_point(scale):
    # the no-CQLF pair scaled towards the edge where a common P stops
    # existing (about 0.845862 with Clarabel): SCS's loose points are
    # accepted only when the strict inequalities hold, checked here
    vertices = [scale * A1_NOCQLF, scale * A2_NOCQLF]
    cert = common_lyapunov(vertices, solver="SCS")
    if cert.certified:
        _independent_check(vertices, cert.P, _pairs(2, False))
    else:
        assert cert.status in ("unverified", "infeasible")
    if scale == 0.84:  # well inside: SCS must manage it
        assert cert.certified


# --------------------------------------------------------------------------
# Bernstein polytope of a polynomial matrix family
# --------------------------------------------------------------------------
def test_bernstein_quadratic_closed_form():
    # theta^2 on [1, 3]: Bernstein coefficients 1, 3 (= 1 + 2 * 1), 9
    poly = bernstein_polytope(lambda th: th[:, :1, None] ** 2, ["x"],
                              [1.0], [3.0])
    assert poly.degrees == (2,) and not poly.exact
    assert np.allclose(poly.vertices.ravel(), [1.0, 3.0, 9.0], atol=1e-12)


def test_bernstein_multiaffine_vertices_are_corner_images():
    def fun(th):
        x, y = th[:, 0], th[:, 1]
        return np.stack([np.stack([1 + x * y, x], -1),
                         np.stack([y, 2 - x], -1)], -2)

    poly = bernstein_polytope(fun, ["x", "y"], [0.0, -1.0], [2.0, 1.0])
    assert poly.degrees == (1, 1) and poly.exact
    corners = fun(np.array(list(itertools.product([0.0, 2.0], [-1.0, 1.0]))))
    assert np.array_equal(np.sort(poly.vertices.reshape(4, -1), axis=0),
                          np.sort(corners.reshape(4, -1), axis=0))


def test_bernstein_against_scipy_bpoly():
    # cubic matrix polynomial: the coefficients reproduce it through
    # scipy's independent Bernstein evaluator
    from scipy.interpolate import BPoly

    def fun(th):
        x = th[:, 0]
        return np.stack([np.stack([x ** 3 - x, 0 * x + 1], -1),
                         np.stack([2 * x ** 2, -x], -1)], -2)

    poly = bernstein_polytope(fun, ["x"], [-1.0], [2.0], max_degree=4)
    assert poly.degrees == (3,)
    bp = BPoly(poly.vertices.reshape(4, 1, 4), [-1.0, 2.0])
    x = np.linspace(-1, 2, 7)
    assert np.allclose(bp(x).reshape(7, 2, 2), fun(x[:, None]), atol=1e-12)


def test_check_perturbation_closed_form():
    # scalar a = 0.5, P = 1: every a + E with |E| <= eps is a contraction
    # iff 0.5 + eps < 1
    A = [np.array([[0.5]])]
    assert check_lyapunov(A, np.eye(1), perturbation=0.49).ok
    assert not check_lyapunov(A, np.eye(1), perturbation=0.51).ok


def test_check_covers_the_vertices_construction_allowance():
    # audit10: the check's estimate (eigvalsh beyond 64 n eps) accepted a
    # vertex within rounding of the circle; the proof covers every matrix
    # within MATRIX_ETA = 1e-11 of each vertex entrywise (its construction is
    # not bounded), by a rigorous bound.  Closed forms: a = 1 - 1e-13, P = 1
    # gives a^2 - 1 = -2e-13, below the estimate's -64 eps (a^2 + 1) = -2.8e-14,
    # yet a (1 + 1e-11) > 1 has no decrease; a = 1 - 1e-9 keeps a (1 + 1e-11)
    # < 1 - 9.9e-10 (decrease 2e-9); a 2 x 2 rotation-scaling r R(0.3) with
    # P = I decreases iff r (1 + 1e-11) < 1 (|A|^T |A| = r^2 (c + s)^2 J is
    # the proof's allowance: r^2 - 1 + 2e-11 r^2 (c + s)^2 < 0)
    from analysis.matrix_verdict import MATRIX_ETA

    a = 1.0 - 1e-13
    assert a * a - 1.0 < -64 * np.finfo(float).eps * (a * a + 1.0)
    assert a * (1.0 + MATRIX_ETA) > 1.0
    chk = check_lyapunov([np.array([[a]])], np.eye(1))
    assert not chk.ok and chk.eta == MATRIX_ETA
    assert check_lyapunov([np.array([[a]])], np.eye(1), eta=0.0).ok
    for bad in (math.nan, math.inf, -1e-3, 1.0, 1e300, "x", ""):
        with pytest.raises(ValueError, match="eta="):
            check_lyapunov([np.array([[a]])], np.eye(1), eta=bad)
    assert check_lyapunov([np.array([[1.0 - 1e-9]])], np.eye(1)).ok
    c, s_ = np.cos(0.3), np.sin(0.3)
    for r, want in ((1.0 - 1e-13, False), (1.0 - 1e-9, True)):
        A = r * np.array([[c, -s_], [s_, c]])
        assert check_lyapunov([A], np.eye(2)).ok is want
    # a certificate the SDP finds is proved: common_lyapunov's check.ok
    cert = common_lyapunov([np.array([[0.5, 0.2], [0.0, 0.9]])])
    assert cert.certified and cert.check.ok and cert.check.eta == MATRIX_ETA


def test_non_polynomial_family_gets_a_remainder():
    # A(x) = 0.9 cos(x) on [0, 0.3]: not a polynomial; the Bernstein form of
    # the best degree plus its remainder covers the family
    def fun(th):
        return 0.9 * np.cos(th[:, :1, None])

    poly = bernstein_polytope(fun, ["x"], [0.0], [0.3], max_degree=3)
    assert not poly.polynomial and not poly.exact
    assert 0.0 < poly.fit_error < 1e-5
    assert poly.remainder == pytest.approx(10 * poly.fit_error)
    cert = common_lyapunov(poly.vertices, perturbation=poly.remainder)
    assert cert.certified and cert.check.perturbation == poly.remainder
    x = np.linspace(0.0, 0.3, 31)[:, None]
    _independent_check(fun(x), cert.P, _pairs(31, False))


def test_cone_force_box_is_never_taken_for_a_polynomial_family():
    # audit10: the cone's rotation factors are not polynomial in c F; on a
    # narrow force box the sampled fit of degree 1 reaches the rounding level
    # (1.2e-14 at servo delay 10 ticks, force (0.2, 0.200001)), which made the
    # family "exact" (the corner images, no remainder) and the certificate an
    # "lmi" proof.  Reference: kappa(10) = 2 sin(x/2) cos(10.5 x)/x, x = c F T,
    # is not affine in F (its second difference over the box, 50 digits, is
    # not 0); the family is an approximation with a sampled remainder
    import mpmath

    T = 1.0 / 300
    kw = dict(servo_delay=10 * T)
    box = {"force": (0.2, 0.200001)}
    poly = plant_polytope("rcm", "perfect", k_d=0.5, box=box, **kw)
    assert not poly.polynomial and not poly.exact
    assert poly.remainder == pytest.approx(10 * poly.fit_error)
    with mpmath.workdps(50):
        def kap(F):
            x = 5 * mpmath.mpf(F) * mpmath.mpf(T)
            return 2 * mpmath.sin(x / 2) * mpmath.cos(10.5 * x) / x
        lo, hi = (mpmath.mpf(v) for v in box["force"])
        assert abs(kap(lo) + kap(hi) - 2 * kap((lo + hi) / 2)) > 1e-20
    r = certify_box("rcm", "perfect", k_d=0.5, box=box, time_variation="frame", **kw)
    assert r.certified and r.proof == "numerical enclosure"
    assert "sampled remainder" in r.claim
    # the tick model covers the factor by its exact ranges: a proof
    assert certify_box("rcm", "perfect", k_d=0.5, box=box, **kw).proof == "lmi"
    # the path's force enters polynomially: exact, proved
    p = plant_polytope("path", "perfect", k_d=0.05, box={"force": (2.0, 2.000001)})
    assert p.polynomial and p.exact


def test_frozen_bound_says_whether_its_sets_are_certified(monkeypatch):
    # audit10: the search interval of certified_kd_max comes from the box
    # corners' stable sets whether or not they are certified (audit7's note);
    # frozen_certified says which.  Marked NOT certified here (the corners'
    # sets replaced by the same sets with certified False): k_d_max is still
    # its own certificate's, the flag False; with k_d_range given, None
    import dataclasses

    import analysis.stability as stab

    T = 1.0 / 300
    kw = dict(servo_delay=0.0, sensor_period=T, sensor_latency=0.0, k_d_tol=0.05)
    r = certified_kd_max("path", "perfect", box={"force": (1.0, 4.0)}, **kw)
    assert r.frozen_certified is True and r.k_d_max is not None
    real = stab.stable_kd_intervals
    monkeypatch.setattr(stab, "stable_kd_intervals",
                        lambda *a, **k: dataclasses.replace(real(*a, **k), certified=False))
    r2 = certified_kd_max("path", "perfect", box={"force": (1.0, 4.0)}, **kw)
    assert r2.frozen_certified is False and r2.k_d_max == r.k_d_max
    r3 = certified_kd_max("path", "perfect", box={"force": (1.0, 4.0)},
                          k_d_range=(0.0, 0.5), **kw)
    assert r3.frozen_certified is None


def test_bernstein_rejects_non_polynomial():
    with pytest.raises(RuntimeError, match="not approximated"):
        bernstein_polytope(lambda th: np.exp(3 * th[:, :1, None]), ["x"],
                           [0.0], [3.0], max_degree=3)
    with pytest.raises(ValueError, match="lower > upper"):
        bernstein_polytope(lambda th: th[:, :1, None], ["x"], [1.0], [0.0])


# --------------------------------------------------------------------------
# the fixture plant over a box
# --------------------------------------------------------------------------
def test_plant_depends_on_force_ctau_human_gain_only_through_a_and_h():
    # the reparametrisation the module docstring relies on: two parameter
    # points with the same a = c(1-c_tau)F s g and h = c c_tau K_h
    import symbolic

    kw = dict(c=0.004, k_d=0.08, servo_period=1 / 300, servo_delay=1 / 300,
              sensor_period=1 / 30, sensor_latency=1 / 30, human_delay=0.05,
              error_scale=22360.68)
    A1 = symbolic.plant_arrays("path", "human", c_tau=0.3, force=2.0,
                               human_gain=300.0, **kw).A
    # c_tau 0.5: force 2 * 0.7 / 0.5 keeps a, K_h 300 * 0.3 / 0.5 keeps h
    A2 = symbolic.plant_arrays("path", "human", c_tau=0.5, force=2.8,
                               human_gain=180.0, **kw).A
    assert np.allclose(A1, A2, rtol=1e-12, atol=1e-12)


def test_tick_level_plant_is_multiaffine_exact():
    # the path with its error sampled every tick (N = 1): affine in (a, h),
    # multi-affine in (F, c_tau, K_h); the corners are the vertices
    poly = plant_polytope("path", "human", k_d=0.05, human_delay=0.01,
                          sensor_period=1 / 300, sensor_latency=0.0,
                          box={"force": (1.0, 4.0), "c_tau": (0.2, 0.5),
                               "human_gain": (100.0, 300.0)})
    assert poly.degrees == (1, 1, 1) and poly.exact and poly.polynomial
    assert poly.vertices.shape[0] == 8 and poly.remainder == 0.0


def test_lifted_plant_degree_in_human_gain():
    # human delay of one frame (10 ticks): the lifted map is affine in K_h;
    # without human delay it is a polynomial of higher degree
    box = {"human_gain": (100.0, 600.0)}
    affine = plant_polytope("path", "human", k_d=0.05, human_delay=1 / 30,
                            box=box)
    assert affine.degrees == (1,) and affine.exact
    poly = plant_polytope("path", "human", k_d=0.05, human_delay=0.0, box=box)
    assert poly.degrees[0] > 1 and not poly.exact
    # the hull contains the family: A(K_h) = sum_i b_i(K_h) C_i, b_i >= 0
    import symbolic
    from scipy.interpolate import BPoly

    from models.params import paper_design

    kw = paper_design("path", "human", k_d=0.05)
    kw.update(human_delay=0.0)
    del kw["human_gain"]
    Kh = np.linspace(100.0, 600.0, 9)
    A = symbolic.plant_arrays("path", "human", human_gain=Kh, **kw).A
    V, n, _ = poly.vertices.shape
    bp = BPoly(poly.vertices.reshape(V, 1, n * n), [100.0, 600.0])
    assert np.allclose(bp(Kh).reshape(-1, n, n), A, rtol=1e-8,
                       atol=1e-8 * np.max(np.abs(A)))


@pytest.mark.parametrize("d_h, affine", [(7, False), (8, True)])
def test_lifted_affinity_boundary(d_h, affine):
    # an h^2 term needs a human reaction to act on its own effect within a
    # frame: t + d + 1 + d_h <= N - 1, i.e. affine iff d + d_h + 2 > N
    # (here d = 1 servo tick, N = 10 ticks per frame)
    poly = plant_polytope("path", "human", k_d=0.05, human_delay=d_h / 300,
                          box={"human_gain": (100.0, 600.0)})
    assert (poly.degrees == (1,)) is affine


def test_poly_uses_common_p_when_it_exists():
    A = [np.array([[0.5]]), np.array([[-0.9]])]
    cert = poly_lyapunov(A)
    assert cert.certified and "(common P)" in cert.solver_status
    assert np.array_equal(cert.P[0], cert.P[1])
    direct = poly_lyapunov(A, common_first=False)
    assert direct.certified and "(common P)" not in direct.solver_status
    _independent_check(A, direct.P, _pairs(2, True))


def test_balanced_polytope_is_an_exact_similarity():
    import symbolic

    from models.params import paper_design

    box = {"force": (0.1, 0.4)}
    poly = plant_polytope("rcm", "perfect", k_d=0.99, box=box, balance=True)
    sc = poly.scaling
    assert np.all(np.log2(sc) == np.round(np.log2(sc)))  # powers of two
    kw = paper_design("rcm", "perfect", k_d=0.99)
    del kw["force"]
    A = symbolic.plant_arrays("rcm", "perfect", force=np.array([0.1, 0.4]),
                              **kw).A
    # D^-1 A D bitwise equal to the scaled corner matrices (exact scaling)
    assert np.array_equal(A * sc[None, None, :] / sc[None, :, None],
                          (A / sc[None, :, None]) * sc[None, None, :])
    # it shrinks the norm (the velocity state carries entries ~ a ~ 200)
    Ab = A * sc[None, None, :] / sc[None, :, None]
    assert np.linalg.norm(Ab, 2, axis=(1, 2)).max() < 0.1 * np.linalg.norm(
        A, 2, axis=(1, 2)).max()
    r = certify_box("rcm", "perfect", k_d=0.99, box=box, time_variation="frame")
    assert r.certified
    _independent_check(A, r.P, _pairs(2, False))  # plant coordinates


def test_certify_box_claim_and_semantics():
    # default: every servo tick (the force is sampled every tick), no assumption
    r = certify_box("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)})
    assert r.certified and r.time_variation == "tick-wise" and r.assumption == "none"
    assert r.dt == pytest.approx(1 / 300)
    assert "every servo tick" in r.claim and "ASSUMES" not in r.claim
    # the lifted model states what it assumes, in the object and the claim
    r = certify_box("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)},
                    time_variation="frame")
    assert r.certified and r.time_variation == "frame-wise"
    assert r.dt == pytest.approx(1 / 30)
    assert "constant within each sensor frame" in r.assumption
    assert "frame" in r.claim and "force in [1, 4]" in r.claim
    assert "ASSUMES the parameters constant within each sensor frame" in r.claim
    r = certify_box("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)},
                    sensor_period=1 / 300, sensor_latency=0.0, time_variation="frame")
    assert r.time_variation == "tick-wise" and "every servo tick" in r.claim
    assert r.assumption == "none"  # the path at the servo rate: the lifted model is the tick model
    # the cone's lifted model uses the current force in its rotation factor
    r = certify_box("rcm", "perfect", k_d=0.5, box={"force": (0.1, 0.4)},
                    time_variation="frame")
    assert "force constant from each sample to the application" in r.assumption
    assert "ASSUMES" in r.claim
    r = certify_box("rcm", "perfect", k_d=0.5, box={"force": (0.1, 0.4)})
    assert r.assumption == "none" and "every force history" in r.claim
    with pytest.raises(ValueError, match="time_variation='frames'"):
        certify_box("rcm", "perfect", k_d=0.5, box={}, time_variation="frames")


# --------------------------------------------------------------------------
# bisection on k_d versus the exact frozen bound
# --------------------------------------------------------------------------
def _frozen_upper(task, user, box, **kw):
    from analysis import stable_kd_intervals

    names = list(box)
    his = []
    for corner in itertools.product(*(box[n] for n in names)):
        iv = stable_kd_intervals(task, user, **kw,
                                 **dict(zip(names, corner))).intervals
        his.append(iv[0][1])
    return min(his)


T = 1.0 / 300.0
#: The path at the servo rate, no delays: e[k+1] = (1 - T a) e[k].
PATH_N1 = dict(servo_delay=0.0, sensor_period=T, sensor_latency=0.0)
A_PER_F = 0.004 * (1 - 0.3) * 22360.679774997898  # a / (F g), paper path


@pytest.mark.parametrize("formulation", ["common", "poly"])
def test_certified_kd_closed_form_scalar_loop(formulation):
    # perfect user, no delays, N = 1: e[k+1] = (1 - T a) e[k] is scalar, so
    # any quadratic function is exact and the certified bound is the frozen
    # bound at the largest force: k_d* = G/(1+G), G = 2/(T c (1-c_tau) F s)
    F_max = 4.0
    G = 2.0 / (T * A_PER_F * F_max)
    r = certified_kd_max("path", "perfect", box={"force": (1.0, F_max)},
                         formulation=formulation, k_d_tol=1e-4, **PATH_N1)
    assert r.frozen_bound[1] == pytest.approx(G / (1 + G), abs=1e-9)
    assert r.k_d_max <= G / (1 + G) <= r.k_d_upper + 1e-9
    assert r.k_d_upper - r.k_d_max <= 1e-4
    assert all(s in lmi._STATUSES for _, s in r.steps)


#: test_tickwise's path certificates are these four (the path's box, both
#: formulations and variations): computed once on one worker (tests/_once.py)
PATH_PERFECT_KD_MAX = pytest.mark.xdist_group("path-perfect-certified-kd-max")


@pytest.mark.parametrize("task, box", [
    ("rcm", {"force": (0.1, 0.4)}),
    pytest.param("path", {"force": (1.0, 4.0)}, marks=PATH_PERFECT_KD_MAX),
])
@pytest.mark.slow
@pytest.mark.parametrize("variation", ["tick", "frame"])
def test_certified_bound_never_exceeds_frozen_bound(task, box, variation):
    import symbolic

    from models.params import paper_design

    frozen = _frozen_upper(task, "perfect", box)
    common = once(certified_kd_max, task, "perfect", box=box, formulation="common",
                  time_variation=variation)
    poly = once(certified_kd_max, task, "perfect", box=box, formulation="poly",
                time_variation=variation)
    for r in (common, poly):
        assert r.k_d_max is not None
        assert r.k_d_max < frozen  # certified <= exact frozen, every vertex
        assert r.frozen_bound[1] == pytest.approx(frozen, abs=1e-12)
        assert r.variation_assumption == r.certificate.assumption
    # re-check the common certificate on plant matrices built here at many
    # forces of the box (any member of the family must satisfy it; for the
    # tick-wise certificate its frame-start matrix P_0 on the lifted frame
    # map, which the chain of per-tick inequalities implies)
    kw = paper_design(task, "perfect", k_d=common.k_d_max)
    del kw["force"]
    A = symbolic.plant_arrays(task, "perfect",
                              force=np.linspace(*box["force"], 21), **kw).A
    P = common.certificate.P
    P = P[0] if isinstance(P, dict) else P
    _independent_check(A, P, _pairs(len(A), False))
    # the poly-quadratic function contains the common one
    assert poly.k_d_max >= common.k_d_max - 1e-12


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------
def test_bad_input():
    A = [np.array([[0.5]])]
    with pytest.raises(ValueError, match="margin"):
        common_lyapunov(A, margin=0.0)
    with pytest.raises(ValueError, match="solver"):
        common_lyapunov(A, solver="NOPE")
    with pytest.raises(ValueError, match="shape"):
        common_lyapunov([np.ones((2, 3))])
    with pytest.raises(ValueError, match="NaN"):
        poly_lyapunov([np.array([[np.nan]])])
    with pytest.raises(ValueError, match="shape"):
        check_lyapunov(A, np.eye(2))
    with pytest.raises(ValueError, match="box parameter 'speed'"):
        certify_box("rcm", "perfect", k_d=0.5, box={"speed": (1, 2)})
    with pytest.raises(ValueError, match="lo <= hi"):
        certify_box("rcm", "perfect", k_d=0.5, box={"force": (0.4, 0.1)})
    with pytest.raises(TypeError, match="both"):
        certify_box("rcm", "perfect", k_d=0.5, box={"force": (0.1, 0.4)},
                    force=0.2)
    with pytest.raises(TypeError, match="unexpected"):
        certify_box("rcm", "perfect", k_d=0.5, box={}, forse=0.2)
    with pytest.raises(ValueError, match="formulation"):
        certify_box("rcm", "perfect", k_d=0.5, box={}, formulation="pdlf")
    with pytest.raises(TypeError, match="k_d"):
        certified_kd_max("rcm", "perfect", box={}, k_d=0.5)
    with pytest.raises(ValueError, match="k_d_tol"):
        certified_kd_max("rcm", "perfect", box={}, k_d_tol=0.0)
    with pytest.raises(ValueError, match="k_d_range"):
        certified_kd_max("rcm", "perfect", box={}, k_d_range=(0.5, 0.2))
    with pytest.raises(ValueError, match="c_tau"):
        certify_box("rcm", "perfect", k_d=0.5, box={"c_tau": (0.0, 1.5)})
