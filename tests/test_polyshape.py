"""The delay ring's shape certificate (analysis.polyshape) against polynomials of known roots.

Reference values: the spectral radii of ``z^e T(z) + b`` from
``numpy.linalg.eigvals`` of the companion matrix (an independent route;
at degrees 14-47 with these coefficients its roots are accurate to ~1e-13,
checked against mpmath below), and 40-digit mpmath roots (``polyroots``) of
the degree-14 cells whose two largest distinct moduli are nearly equal.  A
radius the certificate accepts must equal the reference to the tolerance;
refusals are allowed (counted, so that a kernel that refuses everything
fails).  The families are adversarial: the ring's two largest branches of
nearly equal modulus (``t_1`` swept through the branch switches), the widest
direction at ``theta = 0``, ``T``'s roots next to the ring or just outside it
(the switch between ``T``'s root and the ring), ``dT = 1`` and ``2``.

Mutation checks (each makes a test here fail; run by hand on this code):
the ``4 pi`` of ``_no_root_between`` -> ``6 pi`` and the winding ``n_i``
dropped (``test_shape_radius_equals_the_companion_radius``: wrong radii on
the families; 75 and 68 wrong on a larger draw of them), case I without
``h(theta_a) > 0`` and case II without ``h(theta_b) < 0``
(``test_every_candidate_is_right_or_refused``), the ``|f| < |b|`` test on
``N_i`` removed (``test_the_n_condition_is_needed``, which checks the
mutant itself).  Not caught: the sector tests' margins or the ``h`` test's
disc allowance set to 0 (rounding-level terms).
"""

import numpy as np
import pytest

from analysis import polyshape as ps
from analysis.polystab import _companion_roots


def _exps(e, dT):
    return np.concatenate([np.arange(e + dT, e - 1, -1), [0]])


def _cells(t1, t2, b):
    t1, t2, b = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (t1, t2, b)))
    return np.stack([np.ones(t1.size), t1.ravel(), t2.ravel(), b.ravel()], axis=1)


def _families(rng, e):
    """Adversarial ``z^e (z^2 + t_1 z + t_2) + b`` (coefficients (m, 4)):
    the README rcm/human map's ring cells (``T = z^2 - z + t_2``, ``b`` ~
    1e-3), a sweep of ``t_1`` (the widest direction moves through the
    branches, so that the two largest have nearly equal moduli at the
    switches, and reaches ``theta = 0``), and random ``T`` with real or
    complex roots next to the ring, inside it or just outside."""
    out = []
    t2, b = np.meshgrid(np.linspace(0.70, 0.85, 16), np.linspace(5e-4, 2e-3, 8))
    out.append(_cells(-1.0, t2, b * (0.9 ** (45 - e))))
    out.append(_cells(np.linspace(-1.6, -0.2, 120), 0.5, 1e-3 * (0.9 ** (45 - e))))
    n = 120
    a, c = rng.uniform(0.8, 1.0, n), rng.uniform(-0.6, 0.6, n)
    R0 = a * rng.uniform(0.96, 1.06, n)
    out.append(_cells(-(a + c), a * c, np.abs(R0 ** e * (R0 - a) * (R0 - c))))
    rr, th = rng.uniform(0.8, 1.0, n), rng.uniform(0.05, 1.2, n)
    R0 = rr * rng.uniform(0.96, 1.06, n)
    t1, t2 = -2.0 * rr * np.cos(th), rr * rr
    z0 = R0 * np.exp(1j * rng.uniform(0.0, 1.0, n))
    out.append(_cells(t1, t2, np.abs(z0 ** e * (z0 * z0 + t1 * z0 + t2))))
    return np.concatenate(out)


def _reference(cv, e, dT):
    nd = e + dT
    exps = _exps(e, dT)
    return exps, nd, _companion_roots(cv, nd - exps, nd)


@pytest.mark.parametrize("e", [30, 45])
def test_shape_radius_equals_the_companion_radius(e):
    rng = np.random.default_rng(e)
    cv = _families(rng, e)
    exps, nd, roots = _reference(cv, e, 2)
    ref = np.abs(roots).max(axis=1)
    rho, z, ok = ps.shape_radius(cv, exps, nd, 0.0)
    assert ok.mean() > 0.5
    err = np.abs(rho[ok] - ref[ok])
    np.testing.assert_array_less(err, 5e-10 * np.maximum(1.0, ref[ok]) + 1e-12)
    # the dominant root itself (the iterate, Im > 0)
    np.testing.assert_array_less(np.abs(np.abs(z[ok]) - rho[ok]), 1e-15)
    assert np.all(z[ok].imag > 0)
    # both cases occur, and cells with nearly equal top moduli are accepted
    mods = -np.sort(-np.abs(roots), axis=1)
    gap = (mods[:, 0] - mods[:, 2]) / mods[:, 0]  # 0, 1: the dominant pair
    assert np.min(gap[ok]) < 1e-4


def test_shape_radius_dT1():
    # T = z + t_1, t_1 < 0 (rho decreasing on (0, pi): case II only), T's
    # root inside the ring, next to it or just outside
    rng = np.random.default_rng(4)
    e, n = 45, 300
    a = rng.uniform(0.8, 1.0, n)  # (|b| >= 1e-8: the companion roots to ~1e-12)
    R0 = a * rng.uniform(0.97, 1.15, n)
    b = np.abs(R0 ** e * (R0 - a)) * np.where(rng.random(n) < 0.8, 1.0, 1e-3)
    cv = np.stack([np.ones(n), -a, b], axis=1)
    exps, nd, roots = _reference(cv, e, 1)
    ref = np.abs(roots).max(axis=1)
    rho, z, ok = ps.shape_radius(cv, exps, nd, 0.0)
    assert ok.mean() > 0.5
    np.testing.assert_array_less(np.abs(rho[ok] - ref[ok]), 5e-10 + 1e-12)
    # t_1 > 0 (rho increasing on (0, pi), the widest direction at pi): not
    # this certificate's case, refused
    cv2 = cv.copy()
    cv2[:, 1] = a
    assert not ps.shape_radius(cv2, exps, nd, 0.0)[2].any()


def test_near_equal_top_branches_against_mpmath():
    # e = 12 (degree 14): the t_1 sweep through the branch switches; the
    # accepted cells whose two largest distinct moduli differ by < 1e-3
    # (relative) against 40-digit roots
    import mpmath

    e = 12
    cv = _cells(np.linspace(-1.5, -0.3, 400), 0.5, 0.3)
    exps, nd, roots = _reference(cv, e, 2)
    rho, _, ok = ps.shape_radius(cv, exps, nd, 0.0)
    mods = -np.sort(-np.abs(roots), axis=1)
    gap = (mods[:, 0] - mods[:, 2]) / mods[:, 0]
    assert ok.mean() > 0.5
    pick = np.flatnonzero(ok)[np.argsort(gap[ok])[:4]]
    assert gap[pick].max() < 1e-3
    mpmath.mp.dps = 40
    for i in pick:
        coeffs = [mpmath.mpf(1), mpmath.mpf(cv[i, 1]), mpmath.mpf(cv[i, 2])] + [0] * (e - 1) + [
            mpmath.mpf(cv[i, 3])]
        r = mpmath.polyroots(coeffs, maxsteps=100, extraprec=100)
        ref = float(max(abs(x) for x in r))
        assert abs(rho[i] - ref) < 5e-10
        assert abs(mods[i, 0] - ref) < 1e-12  # the eigenvalue reference itself


def test_every_candidate_is_right_or_refused():
    # Theorem 3 and its tests on every candidate, not only the starts': the
    # exact roots (companion, polished for their discs) in the upper half
    # plane of cells of the families, each as case II's root, and every pair
    # of roots 1 and 2 apart in angle as case I's: an accepted candidate
    # gives the spectral radius; wrong candidates (a pair on one side of the
    # widest direction, a pair with a root between) are refused
    from analysis.polycluster import _polish

    rng = np.random.default_rng(2)
    e = 45
    cv = _families(rng, e)[::9]
    exps, nd, roots = _reference(cv, e, 2)
    ref = np.abs(roots).max(axis=1)
    P = ps._prepare(cv, exps, nd, 0.0)
    assert P["good"].mean() > 0.5
    up = np.where(roots.imag > 1e-9, roots, np.nan)
    ang = np.where(np.isfinite(up), np.angle(up), np.inf)
    order = np.argsort(ang, axis=1)[:, :8]  # the 8 smallest angles (the ring's)
    cand = np.take_along_axis(up, order, axis=1)
    z, ez = _polish(cv.repeat(8, axis=0), exps, nd, 0.0, cand.reshape(-1, 1).copy())
    z, ez = z.reshape(-1, 8), ez.reshape(-1, 8)
    rows = np.arange(cv.shape[0])
    n_ok = n_no = 0
    for j in range(8):
        c2 = ps._case_two(P, rows, z[:, j], ez[:, j], 1e-9)
        assert np.all(np.abs(np.abs(z[c2, j]) - ref[c2]) < 5e-10)
        n_ok += c2.sum()
        n_no += (~c2 & P["good"]).sum()
        for k in (j + 1, j + 2):
            if k >= 8:
                continue
            c1, zd = ps._case_one(P, rows, z[:, j], ez[:, j], z[:, k], ez[:, k], 1e-9)
            assert np.all(np.abs(np.abs(zd[c1]) - ref[c1]) < 5e-10)
            n_ok += c1.sum()
            n_no += (~c1 & P["good"]).sum()
            if k == j + 2:  # a root between: never accepted
                assert not c1.any()
    assert n_ok > 30 and n_no > 300


def test_the_n_condition_is_needed():
    # T's complex pair just outside the ring (|rho_T| = 0.99988): the level
    # set |f| = |b| is not star-shaped, the dominant root (0.98977, next to
    # T's root) is not a ring branch.  Refused; with the test |f| < |b| on
    # N_i removed (_n_max -> 0) the certificate would accept a ring root of
    # modulus 0.96065
    cv = np.array([[1.0, float.fromhex("-0x1.fd637ffdecc39p+0"),
                    float.fromhex("0x1.ffdf9b03e1777p-1"),
                    float.fromhex("0x1.4bc6258bd7067p-10")]])
    exps, nd, roots = _reference(cv, 45, 2)
    ref = np.abs(roots).max()
    assert abs(ref - 0.989770302559828) < 1e-12
    rho, _, ok = ps.shape_radius(cv, exps, nd, 0.0)
    assert not ok[0] or abs(rho[0] - ref) < 5e-10
    orig = ps._n_max
    try:
        ps._n_max = lambda e, K: 0.0 * np.asarray(K)
        rho_m, _, ok_m = ps.shape_radius(cv, exps, nd, 0.0)
    finally:
        ps._n_max = orig
    assert ok_m[0] and abs(rho_m[0] - ref) > 0.02


def test_n_max_and_other_term_against_sampling():
    # _n_max: the largest |1 + v|^e |v| on the circle |v + 1/(2K)| = 1/(2K)
    # against 200 001 samples of it; _other_term: at most the smallest
    # Re z / (z - rho_j) over samples of the disc U_i
    for e in (12, 45):
        for K in (e / 2 + 1, e + 1, e + 1.9):
            phi = np.linspace(0, 2 * np.pi, 200001)
            v = (np.exp(1j * phi) - 1.0) / (2 * K)
            best = np.max(np.abs(1 + v) ** e * np.abs(v))
            M = ps._n_max(e, K)
            assert best <= M <= best * (1 + 1e-6)
    rng = np.random.default_rng(0)
    e = 45
    K = e / 2 + 1
    for _ in range(50):
        ri = rng.uniform(0.3, 1.0) * np.exp(1j * rng.uniform(-np.pi, np.pi))
        rj = rng.uniform(0.3, 1.0) * np.exp(1j * rng.uniform(-np.pi, np.pi))
        beta = ps._other_term(np.array([ri]), np.array([0.0]), np.array([rj]),
                              np.array([0.0]), e)[0]
        C, s = ri * (1 - 0.5 / K), abs(ri) / (2 * K)
        w = C + s * np.sqrt(rng.random(4000)) * np.exp(2j * np.pi * rng.random(4000))
        w = np.concatenate([w, C + s * np.exp(2j * np.pi * np.linspace(0, 1, 4000))])
        assert beta <= np.min((w / (w - rj)).real) + 1e-12
        assert beta >= -e / 2


def test_shape_starts_reach_ring_roots():
    # the two starts (Newton on log z) land on roots of p after polishing,
    # on ring cells of the map-like family
    from analysis.polycluster import _polish

    e = 45
    t2, b = np.meshgrid(np.linspace(0.70, 0.85, 10), np.linspace(5e-4, 2e-3, 10))
    cv = _cells(-1.0, t2, b)
    exps, nd, roots = _reference(cv, e, 2)
    st = ps.shape_starts(cv, exps, nd)
    z, ez = _polish(cv, exps, nd, 0.0, st.copy())
    d = np.abs(z[:, :, None] - roots[:, None, :]).min(axis=2)
    d = np.minimum(d, np.abs(z[:, :, None].conj() - roots[:, None, :]).min(axis=2))
    assert np.mean(d[:, 0] < 1e-9) > 0.9 and np.mean(d[:, 1] < 1e-9) > 0.9
