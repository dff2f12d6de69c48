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
