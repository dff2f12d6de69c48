"""The cluster certificate (analysis.polycluster) against polynomials of known roots.

Reference values are the roots the polynomials are built from (``numpy.poly``
of chosen roots; the rounding of the coefficients moves these well-separated
roots by ~1e-14).  The certificate must never accept a radius that is not
within 1e-9 of the true one, whatever warm starts it is given.
"""

import numpy as np
import pytest

from analysis.polycluster import _cluster_radius, _count_inside, pair_starts, top_starts


def _poly(roots):
    c = np.real(np.poly(roots))
    exps = np.arange(c.size - 1, -1, -1)
    nz = c != 0
    return c[nz][None, :], exps[nz], c.size - 1


def _ring(n, r, phase=0.1):
    th = phase + 2 * np.pi * (np.arange(n // 2) + 0.5) / n
    z = r * np.exp(1j * th)
    return list(z) + list(z.conj())


def _cluster_roots():
    # dominant pair 0.9 e^{+-0.5i}, a real root 5e-5 below it, a ring at 0.5
    return [0.9 * np.exp(0.5j), 0.9 * np.exp(-0.5j), 0.89995] + _ring(44, 0.5)


def test_non_dominant_start_is_refused():
    cv, exps, nd = _poly(_cluster_roots())
    # only the real root 0.89995 (Newton lands on it): a root outside the
    # circle below it is not in any disc, so the count refuses it
    rho, z, ok = _cluster_radius(cv, exps, nd, 0.0, np.array([[0.89995 + 0j]]))
    assert not ok[0] or abs(rho[0] - 0.9) <= 1e-9


def test_cluster_of_near_equal_modulus_is_certified():
    cv, exps, nd = _poly(_cluster_roots())
    starts = np.array([[0.89995 + 0j, 0.9 * np.exp(0.5j) * (1 + 1e-4)]])
    rho, z, ok = _cluster_radius(cv, exps, nd, 0.0, starts)
    assert ok[0] and abs(rho[0] - 0.9) <= 1e-9


def test_near_double_root_from_pair_starts():
    # two real roots 4e-3 apart above a ring: both found from one start
    # (1e-4 apart, the dense coefficients' rounding alone widens the discs
    # to 1e-8: refused, never wrong)
    roots = [0.7 + 2e-3, 0.7 - 2e-3] + _ring(20, 0.3)
    cv, exps, nd = _poly(roots)
    rho, z, ok = _cluster_radius(cv, exps, nd, 0.0, pair_starts(np.array([0.7 + 0j])))
    assert ok[0] and abs(rho[0] - (0.7 + 2e-3)) <= 1e-9
    roots = [0.7 + 5e-5, 0.7 - 5e-5] + _ring(40, 0.4)
    cv, exps, nd = _poly(roots)
    rho, z, ok = _cluster_radius(cv, exps, nd, 0.0, pair_starts(np.array([0.7 + 0j])))
    assert not ok[0] or abs(rho[0] - (0.7 + 5e-5)) <= 1e-9


def test_count_inside_against_known_roots():
    roots = [1.5, -1.2, 0.9 * np.exp(2j), 0.9 * np.exp(-2j)] + _ring(20, 0.6)
    cv, exps, nd = _poly(roots)
    R = np.array([0.3, 0.8, 1.0, 1.3, 2.0])
    count, ok = _count_inside(np.repeat(cv, R.size, axis=0), exps, nd, R, 0.0)
    assert ok.all()
    assert count.tolist() == [0, 20, 22, 23, 24]


def test_top_part_roots_start_the_unstable_pair():
    # z^45 (z^2 - 2.2 z + 1.6) + 1e-3: the pair of the quadratic (|z| = 1.26)
    # is outside the delay ring (|z| ~ 0.86); its roots are the top part's
    cv = np.array([[1.0, -2.2, 1.6, 1e-3]])
    exps = np.array([47, 46, 45, 0])
    st = top_starts(cv, exps, 47)
    q = np.roots([1.0, -2.2, 1.6])
    assert st.shape == (1, 2)
    assert np.nanmin(np.abs(st[0] - q[q.imag >= 0][0])) < 1e-12
    rho, z, ok = _cluster_radius(cv, exps, 47, 0.0, st)
    C = np.zeros((47, 47))
    C[0, [0, 1, 46]] = [2.2, -1.6, -1e-3]
    C[np.arange(1, 47), np.arange(46)] = 1.0
    ref = np.abs(np.linalg.eigvals(C)).max()  # independent: companion eigenvalues
    assert ok[0] and abs(rho[0] - ref) <= 1e-9 * ref


def test_split_count_against_companion_eigenvalues():
    # z^45 (z^2 - 2.2 z + 1.6) + 1e-3: Rouche against the top part decides
    # the circles between the delay ring (|z| ~ 0.86) and the pair (1.265)
    # and outside the pair; the argument principle the others.  Reference:
    # companion eigenvalues (an independent route)
    from analysis.polycluster import _split_count

    cv = np.array([[1.0, -2.2, 1.6, 1e-3]])
    exps = np.array([47, 46, 45, 0])
    C = np.zeros((47, 47))
    C[0, [0, 1, 46]] = [2.2, -1.6, -1e-3]
    C[np.arange(1, 47), np.arange(46)] = 1.0
    mods = np.abs(np.linalg.eigvals(C))
    R = np.array([0.5, 0.8, 0.86, 0.9, 1.0, 1.2, 1.3, 2.0])
    count, ok = _count_inside(np.repeat(cv, R.size, axis=0), exps, 47, R, 0.0)
    assert ok.all() and count.tolist() == [int((mods < r).sum()) for r in R]
    a = np.zeros((R.size, 48))
    for col, e in enumerate(exps):
        a[:, e] = cv[0, col] * R ** e
    dev = 1e-13 * np.abs(a)
    cs, oks = _split_count(a, dev, exps, 47)
    assert oks.tolist() == [False, False, False, True, True, False, False, True]
    assert cs[oks].tolist() == [int((mods < r).sum()) for r in R[oks]]


@pytest.mark.parametrize("C", [1, 2, 3, 4, 6])
def test_small_column_orders_equal_numpys(C):
    # analysis.polycluster._order_desc (compare-exchanges for C <= 4) sorts
    # each row descending like argsort (with ties and -inf), and _kept_first
    # equals argsort(~keep, kind="stable") (numpy's own routines as the
    # reference)
    from analysis.polycluster import _kept_first, _order_desc

    rng = np.random.default_rng(C)
    key = np.where(rng.random((2000, C)) < 0.3, -np.inf,
                   rng.integers(0, 4, (2000, C)).astype(float))
    o = _order_desc(key)
    np.testing.assert_array_equal(np.take_along_axis(key, o, 1), -np.sort(-key, axis=1))
    np.testing.assert_array_equal(np.sort(o, axis=1), np.tile(np.arange(C), (2000, 1)))
    keep = rng.random((2000, C)) < 0.5
    np.testing.assert_array_equal(_kept_first(keep), np.argsort(~keep, axis=1, kind="stable"))


def test_rouche_discs_hold_exactly_one_root():
    # analysis.polycluster._rouche_discs at centres 1e-13..1e-3 (relative)
    # off a root of z^45 (z^2 + t1 z + t2) + b with near-double dominant
    # pairs (separation 1e-6..1e-2) and simple ones: every finite disc holds
    # exactly one companion root (the roots are separated by >= 1e-6, the
    # discs of interest are < 1e-9); reference: companion eigenvalues of the
    # same coefficients (accurate to ~1e-13 here).  The S_2 term matters:
    # without it discs at the farther centres hold no root (checked)
    from analysis.polycluster import _rouche_discs
    from analysis.polystab import _companion_roots, _p_and_dp

    rng = np.random.default_rng(8)
    e, nd = 45, 47
    exps = np.array([47, 46, 45, 0])
    m = 300
    # T = (z - a)(z - a (1 + s)) near the ring's radius: near-double pairs
    a = rng.uniform(0.9, 0.97, m)
    s = 10.0 ** rng.uniform(-6, -2, m)
    b = a ** e * (a * s) ** 2 * rng.uniform(0.3, 3.0, m)
    cv = np.stack([np.ones(m), -a * (2 + s), a * a * (1 + s), b], axis=1)
    roots = _companion_roots(cv, nd - exps, nd)
    top = roots[np.arange(m), np.argmax(np.abs(roots), axis=1)]
    off = 10.0 ** rng.uniform(-13, -3, m) * np.exp(2j * np.pi * rng.random(m))
    z = (top * (1 + off))[:, None]
    p, dp = _p_and_dp(z, cv, exps)
    S, dS = _p_and_dp(np.abs(z), np.abs(cv), exps)
    g = 10.0 * (nd + 1) * np.finfo(float).eps
    num, den = (np.abs(p) + g * S)[:, 0], (np.abs(dp) - g * dS)[:, 0]
    r = _rouche_discs(num, den, np.abs(z[:, 0]), np.abs(cv), exps, 0.0)
    fin = np.isfinite(r)
    assert 50 < fin.sum() < m  # accepted near the roots, refused far from them
    inside = (np.abs(roots[fin] - z[fin]) <= r[fin, None] + 1e-13 * np.abs(z[fin])).sum(axis=1)
    np.testing.assert_array_equal(inside, 1)
    # twice the Newton step's bound: nd / 2 times below the Newton disc
    np.testing.assert_allclose(r[fin], 2.0 * num[fin] / den[fin], rtol=1e-11)


def test_near_double_pairs_of_the_readme_map_are_certified():
    # the README rcm/human map's two cells that fell back to eigenvalues
    # (dominant pairs 0.937521632773 +- 3.33e-4 i and 0.937523149897 +-
    # 1.77e-4 i; their Newton discs 6.3e-10 and 1.2e-9 are wider than the
    # 5e-10 allowed): the ring stage's cluster certificate with the Rouche
    # disc of the converged pair; reference: the largest companion root
    # refined by Newton's method in 40-digit mpmath arithmetic (the next
    # modulus is 0.05 below it)
    import mpmath

    from analysis.polyring import ring_pair_starts
    from analysis.polystab import _companion_roots

    exps, nd = np.array([47, 46, 45, 0]), 47
    ref = {"0x1.4a83ade98af8ep-5": "0x1.0621387f5c20bp-10",
           "0x1.4a7e3436c2537p-5": "0x1.0624439dbee4cp-10"}
    mpmath.mp.dps = 40
    for t2, b in ref.items():
        cv = np.array([[1.0, -1.0, float.fromhex(t2), float.fromhex(b)]])
        st = np.empty((1, 3), dtype=complex)
        st[:, :2] = ring_pair_starts(cv, exps, nd)
        st[:, 2] = top_starts(cv, exps, nd)[0, 0] * (1 + 1e-3j)
        rho, z, ok = _cluster_radius(cv, exps, nd, 0.0, st, tries=1)
        assert ok[0]
        roots = _companion_roots(cv, nd - exps, nd)[0]
        mods = np.sort(np.abs(roots))
        assert mods[-1] - mods[-3] > 0.04  # the pair, then 0.05 below
        t2m, bm = mpmath.mpf(cv[0, 2]), mpmath.mpf(cv[0, 3])
        top = mpmath.mpc(complex(roots[np.argmax(np.abs(roots))]))
        for _ in range(30):  # Newton, 40 digits (the pair is 3.5e-4 apart)
            top -= ((top * top - top + t2m) * top ** 45 + bm) / (
                (47 * top - 46) * top ** 45 + 45 * t2m * top ** 44)
        assert abs(((top * top - top + t2m) * top ** 45 + bm)) < mpmath.mpf(10) ** -35
        assert abs(rho[0] - float(abs(top))) < 5e-10
        assert abs(abs(top.imag) - 2.6e-4) < 1e-4 and abs(z[0].imag - abs(top.imag)) < 1e-9


def test_real_first_ring_start_reaches_the_near_real_pair():
    # three of the README rcm/human map's switch cells (T's real root next
    # to the ring; the shape certificate refuses them): the widest direction
    # is theta* = 0, so ring_pair_starts' first branch is real, and Newton
    # from a real start stays real: it never reached the dominant pair
    # (Im 1.3e-3, 8.5e-3, 1.2e-2 of a 0.937 modulus; 230 such cells of the
    # map's 934 cycled for all 20 steps).  polynodes._ring_stage_starts
    # moves it off the axis (_RING_OFF); its polished disc then holds the
    # dominant root.  Reference: the largest companion root refined by
    # Newton's method in 40-digit mpmath arithmetic.
    import mpmath

    from analysis.polycluster import _polish
    from analysis.polynodes import _ring_stage, _ring_stage_starts
    from analysis.polystab import _companion_roots

    exps, nd = np.array([47, 46, 45, 0]), 47
    cells = [("0x1.4ad185f1d6e21p-5", "0x1.0623a941b6014p-10"),
             ("0x1.57c1a2f5e3c89p-5", "0x1.062056134e13cp-10"),
             ("0x1.654b0975cccb8p-5", "0x1.06209b38c0d85p-10")]
    cv = np.array([[1.0, -1.0, float.fromhex(t2), float.fromhex(b)] for t2, b in cells])
    st = _ring_stage_starts(cv, exps, nd)
    z_real, e_real = _polish(cv, exps, nd, 0.0, st[:, :1].real + 0j)
    assert not (2.0 * e_real <= 1e-9).any()  # the real start: no disc
    assert (st[:, 0].imag > 0).all()
    z, e = _polish(cv, exps, nd, 0.0, st[:, :1].copy())
    z, e = z[:, 0], e[:, 0]
    assert (2.0 * e <= 1e-9).all()
    roots = _companion_roots(cv, nd - exps, nd)
    mpmath.mp.dps = 40
    rho_ref = []
    for i in range(3):
        t2m, bm = mpmath.mpf(cv[i, 2]), mpmath.mpf(cv[i, 3])
        top = mpmath.mpc(complex(roots[i, np.argmax(np.abs(roots[i]))]))
        for _ in range(30):
            top -= ((top * top - top + t2m) * top ** 45 + bm) / (
                (47 * top - 46) * top ** 45 + 45 * t2m * top ** 44)
        assert abs((top * top - top + t2m) * top ** 45 + bm) < mpmath.mpf(10) ** -35
        top = complex(top.real, abs(top.imag))
        assert 1e-3 < top.imag < 2e-2
        assert abs(z[i] - top) <= e[i] + 1e-15  # its disc holds the pair's root
        rho_ref.append(abs(top))
    # and the ring stage certifies the three
    rho, zdom = np.full(3, np.nan), np.full(3, np.nan + 0j)
    left, _ = _ring_stage(np.arange(3), cv, nd, exps, 0.0, rho, zdom)
    assert left.size == 0
    np.testing.assert_allclose(rho, rho_ref, rtol=0, atol=5e-10)


def test_polish_without_the_lost_test_accepts_the_same_discs():
    # analysis.polycluster._polish(lost=False) (the first pass, the shape and
    # ring stages): starts far outside every root (lost ones) and non-finite
    # starts run their steps instead of stopping; no disc of theirs is
    # accepted, and the accepted discs are those of lost=True.  Independent
    # check: every accepted disc holds a root (companion eigenvalues)
    from analysis.polycluster import _polish
    from analysis.polystab import _RHO_TOL, _companion_roots

    rng = np.random.default_rng(7)
    m = 60
    exps = np.array([47, 46, 45, 0])
    cv = np.ones((m, 4))
    cv[:, 1] = -1.0
    cv[:, 2] = np.geomspace(3e-5, 7e-3, m)
    cv[:, 3] = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(-4, -2.5, m)
    roots = _companion_roots(cv, 47 - exps, 47)
    near = roots[np.arange(m), np.argmax(np.abs(roots), axis=1)]
    starts = np.stack([near * (1 + 1e-3), 30.0 * (1 + 1j) * np.ones(m), 1e6 * np.ones(m),
                       np.full(m, np.nan + 0j), near.conj() * (1 - 2e-2)], axis=1)
    z1, e1 = _polish(np.repeat(cv, 5, axis=0), exps, 47, 0.0, starts.reshape(-1, 1))
    z0, e0 = _polish(np.repeat(cv, 5, axis=0), exps, 47, 0.0, starts.reshape(-1, 1), lost=False)
    acc = [2.0 * e <= _RHO_TOL * np.maximum(1.0, np.abs(z)) for z, e in ((z1, e1), (z0, e0))]
    assert np.array_equal(acc[0], acc[1])
    acc = acc[0].reshape(m, 5)
    assert acc[:, 0].all() and not acc[:, 1:4].any()
    zz, ee = z0.reshape(m, 5), e0.reshape(m, 5)
    for i, j in zip(*np.nonzero(acc)):
        dist = np.abs(roots[i] - zz[i, j]).min()
        assert dist <= ee[i, j] * (1 + 1e-9) + 1e-15


@pytest.mark.parametrize("crel", [np.inf, np.nan])
def test_count_verdicts_with_an_unbounded_error_prove_nothing(crel):
    """A group whose coefficients' relative error bound is not finite (the
    circle fixture's inexact group, ``gain_map.py --task circle``) proves no
    verdict, and without the RuntimeWarning of inf * 0 in the box (the
    warning turned into an error here); the same rows with a bound of 1e-12
    are proved, stable and unstable as their roots (numpy's) say."""
    import warnings

    from analysis.polyradius import _count_verdicts

    # w^4 - 0.25 w^2 + 0.01 (|w| 0.447, 0.224) and w^4 - 2 w^2 + 0.5 (|w|
    # 1.307, 0.541): zero coefficients, whose box is inf * 0 with crel = inf
    co = np.array([[1.0, 0.0, -0.25, 0.0, 0.01], [1.0, 0.0, -2.0, 0.0, 0.5]])
    st, ok = _count_verdicts(co, 1e-12)
    want = [np.all(np.abs(np.roots(r)) < 1) for r in co]
    assert ok.all() and list(st) == want and want == [True, False]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        st, ok = _count_verdicts(co, crel)
    assert not ok.any() and not st.any()
