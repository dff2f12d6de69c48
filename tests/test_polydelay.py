"""The delay-line kernels (analysis.polydelay) against polynomials of known roots.

Reference values: the zero counts and spectral radii of ``z^e T(z) + b`` from
``numpy.linalg.eigvals`` of its companion matrix (an independent route; at the
degrees used here, 20-48 with coefficients of order 1, its roots are accurate
to ~1e-12, far inside the margins the cases are drawn with), and the roots the
top parts are built from.  A count or a radius that a kernel accepts must
equal the reference; refusals are allowed (and counted, so that a kernel that
refuses everything fails).
"""

import numpy as np
import pytest

from analysis.polydelay import (
    _delay_line_radius,
    _ring_count,
    _rouche_top_count,
    ring_starts,
    top_split,
)
from analysis.polystab import _companion_roots


def _delay_lines(rng, m, e, dT=2):
    """``m`` random monic ``z^e T(z) + b`` (T monic of degree dT, random
    real/complex roots of modulus 0.2-2, b of either sign, |b| 1e-6..1e-1):
    nonzero coefficients (m, dT + 2), exponents, degree, all roots."""
    nd = e + dT
    tc = np.zeros((m, dT + 1))
    for i in range(m):
        if dT == 2 and rng.random() < 0.5:
            z = rng.uniform(0.2, 2.0) * np.exp(1j * rng.uniform(0.05, np.pi - 0.05))
            r = [z, np.conj(z)]
        else:
            r = rng.uniform(0.2, 2.0, dT) * rng.choice([-1.0, 1.0], dT)
        tc[i] = np.real(np.poly(r))
    b = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(-6, -1, m)
    cv = np.concatenate([tc, b[:, None]], axis=1)
    exps = np.concatenate([np.arange(nd, e - 1, -1), [0]])
    cols = nd - exps
    roots = _companion_roots(cv, cols, nd)
    return cv, exps, nd, roots


def test_top_split_finds_the_delay_line():
    assert top_split(np.array([47, 46, 45, 0]), 47) == (2, 45, 2)
    assert top_split(np.array([47, 46, 45, 44, 0]), 47) == (3, 44, 3)
    assert top_split(np.array([3, 2, 1, 0]), 3) is None          # no gap
    assert top_split(np.array([12, 0]), 12) is None             # T of degree 12 > 8


@pytest.mark.parametrize("e", [20, 45])
def test_counts_equal_the_companion_counts(e):
    rng = np.random.default_rng(e)
    cv, exps, nd, roots = _delay_lines(rng, 400, e)
    mods = np.sort(np.abs(roots), axis=1)
    # circles between two consecutive root moduli (gaps > 1e-6 relative) and
    # at random radii
    j = rng.integers(nd - 6, nd, cv.shape[0])
    lo, hi = mods[np.arange(cv.shape[0]), j - 1], mods[np.arange(cv.shape[0]), j]
    R = np.where(rng.random(cv.shape[0]) < 0.5, 0.5 * (lo + hi),
                 rng.uniform(0.3, 2.5, cv.shape[0]))
    gap = np.min(np.abs(mods - R[:, None]), axis=1) / R
    use = gap > 1e-6
    cv, roots, R = cv[use], roots[use], R[use]
    ref = np.sum(np.abs(roots) < R[:, None], axis=1)
    c1, ok1 = _rouche_top_count(cv, exps, nd, R, 0.0)
    c2, ok2 = _ring_count(cv, exps, nd, R, 0.0)
    np.testing.assert_array_equal(c1[ok1], ref[ok1])
    np.testing.assert_array_equal(c2[ok2], ref[ok2])
    assert ok1.mean() > 0.2 and ok2.mean() > 0.6 and (ok1 | ok2).mean() > 0.7


def test_ring_count_between_near_equal_moduli():
    # T's roots inside a ring of e roots of nearly equal modulus (the cone's
    # loop near k_d = 1): circles half way between the two largest distinct
    # moduli, gaps 1e-5..1e-2 relative
    rng = np.random.default_rng(3)
    cv, exps, nd, roots = _delay_lines(rng, 600, 45)
    up = np.where(roots.imag < -1e-12, np.nan, roots)
    mods = -np.sort(-np.nan_to_num(np.abs(up), nan=-1.0), axis=1)
    R = 0.5 * (mods[:, 0] + mods[:, 1])
    gap = (mods[:, 0] - mods[:, 1]) / mods[:, 0]
    sel = (gap > 1e-5) & (gap < 1e-2)
    cv, roots, R = cv[sel], roots[sel], R[sel]
    assert sel.sum() > 50
    ref = np.sum(np.abs(roots) < R[:, None], axis=1)
    c, ok = _ring_count(cv, exps, nd, R, 0.0)
    np.testing.assert_array_equal(c[ok], ref[ok])
    assert ok.mean() > 0.8


def test_counts_refuse_a_root_on_the_circle():
    # z^2 (z - 0.5)... a ring root exactly on |z| = R: z^e T(z) + b with b
    # chosen so that z = R is a root; neither count may claim a number
    e, R = 30, 0.9
    T = np.array([1.0, -0.3, 0.02])
    b = -(R ** e) * np.polyval(T, R)
    cv = np.array([[1.0, -0.3, 0.02, b]])
    exps = np.array([e + 2, e + 1, e, 0])
    for f in (_rouche_top_count, _ring_count):
        _, ok = f(cv, exps, e + 2, np.array([R]), 0.0)
        assert not ok[0]


def test_delay_line_radius_equals_the_companion_radius():
    rng = np.random.default_rng(7)
    cv, exps, nd, roots = _delay_lines(rng, 400, 45)
    ref = np.abs(roots).max(axis=1)
    rho, z, ok, R, q = _delay_line_radius(cv, exps, nd, 0.0)
    assert ok.mean() > 0.3
    np.testing.assert_array_less(np.abs(rho[ok] - ref[ok]), 1e-9 * np.maximum(1.0, ref[ok]))
    # exactly q roots outside R, where accepted
    np.testing.assert_array_equal(np.sum(np.abs(roots[ok]) > R[ok, None], axis=1), q[ok])


def test_ring_starts_reach_the_dominant_ring_root():
    # T's roots well inside the ring: the dominant root is a ring root, and
    # Newton from one of the starts reaches it
    from analysis.polycluster import _polish

    rng = np.random.default_rng(11)
    cv, exps, nd, roots = _delay_lines(rng, 300, 45)
    ring = np.abs(roots).max(axis=1) > 1.05 * np.abs(
        np.stack([np.roots(c[:3]) for c in cv])).max(axis=1)
    assert ring.sum() > 30
    st = ring_starts(cv[ring], exps, nd)
    z, e = _polish(cv[ring], exps, nd, 0.0, st.copy())
    dom = np.abs(roots[ring]).max(axis=1)
    hit = np.min(np.abs(np.abs(z) - dom[:, None]), axis=1) < 1e-9 * dom
    assert hit.mean() > 0.95


@pytest.mark.parametrize("dT", [1, 2])
def test_ring_pair_starts_reach_the_two_largest_ring_roots(dT):
    # T's roots well inside the ring: Newton from the two starts
    # (analysis.polyring.ring_pair_starts: the widest direction in closed
    # form) reaches the dominant root and the largest distinct modulus below
    # it (companion roots), and the cluster certificate with one radius
    # between them decides the cell to the companion radius
    from analysis.polycluster import _cluster_radius, _polish
    from analysis.polyring import ring_pair_starts

    rng = np.random.default_rng(11)
    cv, exps, nd, roots = _delay_lines(rng, 300, 45, dT)
    tr = np.stack([np.roots(c[:dT + 1]) for c in cv])
    ring = np.abs(roots).max(axis=1) > 1.05 * np.abs(tr).max(axis=1)
    assert ring.sum() > 60
    st = ring_pair_starts(cv[ring], exps, nd)
    z, _ = _polish(cv[ring], exps, nd, 0.0, st.copy())
    mods = -np.sort(-np.abs(roots[ring]), axis=1)
    sec = np.array([m[np.flatnonzero(m < m[0] * (1 - 1e-12))[0]] for m in mods])
    assert np.mean(np.abs(np.abs(z[:, 0]) - mods[:, 0]) < 1e-9 * mods[:, 0]) > 0.95
    assert np.mean(np.abs(np.abs(z[:, 1]) - sec) < 1e-9 * sec) > 0.95
    rho, _, ok = _cluster_radius(cv[ring], exps, nd, 0.0, st, tries=1)
    assert ok.mean() > 0.95
    np.testing.assert_array_less(np.abs(rho[ok] - mods[ok, 0]), 1e-9)


def test_top_discs_hold_the_roots_of_t():
    # the closed-form discs of T's roots (analysis.polydelay._top_discs,
    # deg T <= 2) against 30-digit roots (mpmath), T with real, complex and
    # nearly double roots: each disc holds its root, where ok
    import mpmath

    from analysis.polydelay import _top_discs, _top_roots

    rng = np.random.default_rng(3)
    for dT in (1, 2):
        tc = np.ones((200, dT + 1))
        tc[:, 1:] = rng.uniform(-2, 2, (200, dT))
        if dT == 2:  # nearly double: b^2 - 4c ~ 1e-12..1e-4
            k = np.arange(0, 200, 4)
            tc[k, 2] = tc[k, 1] ** 2 / 4.0 * (1.0 + 10.0 ** rng.uniform(-12, -4, k.size)
                                              * rng.choice([-1.0, 1.0], k.size))
        r = _top_roots(tc, dT)
        d, ok = _top_discs(tc, dT, r)
        assert ok.mean() > 0.7
        with mpmath.workdps(30):
            for i in np.flatnonzero(ok):
                ex = mpmath.polyroots([mpmath.mpf(float(c)) for c in tc[i]])
                for j in range(dT):
                    near = min(abs(mpmath.mpc(r[i, j].real, r[i, j].imag) - x) for x in ex)
                    assert float(near) <= d[i, j]


def test_aberth_outer_roots_or_not_converged():
    # the table's node roots (analysis.polyradius._aberth) from the roots of a
    # neighbouring polynomial: where it reports convergence, the 3 outermost
    # moduli equal the companion eigenvalues' (a false convergence, a wandering
    # inner root stepping into the outer ones, must be reported as not
    # converged); near and far starts
    from analysis.polyradius import _aberth

    rng = np.random.default_rng(5)
    cv, exps, nd, roots = _delay_lines(rng, 200, 40)
    cv2 = cv.copy()
    cv2[:, 1:] *= 1.0 + rng.choice([1e-3, 3e-2, 0.3], (cv.shape[0], 1))
    ref = _companion_roots(cv2, nd - exps, nd)
    z, conv = _aberth(cv2, exps, roots)
    top = np.sort(np.abs(z), axis=1)[:, -3:]
    top_ref = np.sort(np.abs(ref), axis=1)[:, -3:]
    assert conv.mean() > 0.5
    np.testing.assert_allclose(top[conv], top_ref[conv], rtol=1e-9)


def test_ring_count_crossing_on_the_sample_at_pi_is_counted_once():
    # c = z^e T / b is real on theta = pi (a sample of the ring count): with
    # -1 < c(-R) < 0 there the crossing there does not count; the arcs either
    # side of pi took their turn indices from differently rounded chi and both
    # counted it (found by the audit: 8 zeros claimed in |z| < 1.0642 where the
    # polynomial has 9, on every R in 1.059-1.0697 around the ring pair at
    # |z| = 1.06421).  Reference: companion eigenvalues (the nearest modulus
    # is >= 5e-6 relative away from every R used)
    cv = np.array([[1.0, -1.218920502464244, -5.228378304754636, -2.2216664822105625,
                    -0.46033613053088573, 8.27257626835431]])
    exps = np.array([16, 15, 14, 13, 12, 0])
    roots = _companion_roots(cv, 16 - exps, 16)[0]
    R = np.concatenate([np.linspace(1.0595, 1.0695, 41), [1.0642013668333126]])
    R = R[np.min(np.abs(np.abs(roots)[None, :] - R[:, None]), axis=1) > 5e-6 * R]
    ref = np.sum(np.abs(roots)[None, :] < R[:, None], axis=1)
    c, ok = _ring_count(np.repeat(cv, R.size, axis=0), exps, 16, R, 0.0)
    assert ok.mean() > 0.9
    np.testing.assert_array_equal(c[ok], ref[ok])


def _complex_form_discs(tc, r, tdev=None):
    # the former complex form of the dT = 2 discs (both columns in complex
    # arithmetic), written out: the reference of the real-arithmetic path
    ar = np.abs(r)
    t1, t2 = tc[:, 1, None], tc[:, 2, None]
    a1 = np.abs(t1)
    p = (r + t1) * r + t2
    dp = 2.0 * r + t1
    S = (ar + a1) * ar + np.abs(t2)
    dS = 2.0 * ar + a1
    g = 10.0 * 3 * np.finfo(float).eps
    num, den = np.abs(p) + g * S, np.abs(dp) - g * dS
    if tdev is not None:
        d0, d1, d2 = tdev[:, 0, None], tdev[:, 1, None], tdev[:, 2, None]
        num = num + ((d0 * ar + d1) * ar + d2)
        den = den - (2.0 * d0 * ar + d1)
    d = 2 * num / np.where(den > 0, den, np.nan) * (1.0 + 8.0 * np.finfo(float).eps)
    d[~np.isfinite(d)] = np.inf
    ok = np.isfinite(d).all(axis=1) & (np.abs(r[:, 1] - r[:, 0])
                                       > (d[:, 1] + d[:, 0]) * (1.0 + 1e-12))
    return d, ok


def test_top2_discs_equal_the_complex_form_and_hold_the_box_roots():
    # deg T = 2: the discs with the second column in real arithmetic (real
    # pairs) or copied from the first (conjugate pairs), _top_discs and
    # analysis.polyring._box_top_discs, bitwise equal to the complex form on
    # real, complex, double, nearly double, zero, nan and inf rows and with
    # the columns swapped; a row of two unrelated complex roots takes the
    # complex form.  Independent check: every root of random members of the
    # box (40-digit quadratic formula, mpmath) lies in its disc, where ok
    import mpmath

    from analysis.polydelay import _pair_rows, _top_discs, _top_roots
    from analysis.polyring import _box_top_discs

    rng = np.random.default_rng(11)
    m = 400
    tc = np.ones((m, 3))
    tc[:, 1:] = rng.uniform(-2, 2, (m, 2))
    k = np.arange(0, m, 5)
    tc[k, 2] = tc[k, 1] ** 2 / 4.0 * (1.0 + 10.0 ** rng.uniform(-14, -4, k.size)
                                      * rng.choice([-1.0, 1.0], k.size))
    tc[1::9, 2] = tc[1::9, 1] ** 2 / 4.0  # double (where exact)
    tc[2::11, 2] = 0.0
    tc[3::13, 1] = 0.0
    tc[4, 1], tc[6, 2] = np.nan, np.inf
    tdev = np.abs(tc) * 10.0 ** rng.uniform(-14, -8, (m, 1))
    tdev[:, 0] = 0.0
    r = _top_roots(tc, 2)
    assert _pair_rows(r) and (np.abs(r.imag) > 0).sum() > 50
    with np.errstate(all="ignore"):
        for rr in (r, r[:, ::-1].copy()):
            for dev in (None, tdev):
                d, ok = _top_discs(tc, 2, rr) if dev is None else _box_top_discs(tc, dev, 2, rr)
                d_ref, ok_ref = _complex_form_discs(tc, rr, dev)
                assert np.array_equal(ok, ok_ref)
                assert np.array_equal(d, d_ref)
        odd = r.copy()
        odd[7, 1] = 0.3 + 0.4j  # not a pair: the complex form
        assert not _pair_rows(odd)
        d, ok = _box_top_discs(tc, tdev, 2, odd)
        d_ref, ok_ref = _complex_form_discs(tc, odd, tdev)
        assert np.array_equal(d, d_ref) and np.array_equal(ok, ok_ref)
        # the first pass's blocks: the rows of real roots as a real array,
        # the rows of conjugate pairs alone (the second column copied)
        real = (r.imag == 0).all(axis=1)
        for rows, rr in ((real, r[real].real), (~real, r[~real])):
            d, ok = _top_discs(tc[rows], 2, rr)
            d_ref, ok_ref = _complex_form_discs(tc[rows], r[rows])
            assert np.array_equal(d, d_ref) and np.array_equal(ok, ok_ref)
        d, ok = _box_top_discs(tc, tdev, 2, r)
    assert ok.mean() > 0.7
    with mpmath.workdps(40):
        for i in np.flatnonzero(ok)[::4]:
            for _ in range(3):
                b, c = (mpmath.mpf(float(tc[i, j])) + mpmath.mpf(float(tdev[i, j]))
                        * mpmath.mpf(float(rng.uniform(-1, 1))) for j in (1, 2))
                s = mpmath.sqrt(b * b - 4 * c)
                for j in range(2):  # each disc holds a root of the member
                    near = min(abs(mpmath.mpc(r[i, j].real, r[i, j].imag) - x)
                               for x in ((-b + s) / 2, (-b - s) / 2))
                    assert float(near) <= d[i, j]


def _complex_form_roots(tc):
    # the former complex form of _top_roots (dT = 2), written out: the
    # reference of its real-arithmetic path
    b, c = tc[:, 1], tc[:, 2]
    disc = b * b - 4.0 * c
    re = disc >= 0
    s = np.sqrt(np.where(re, disc, 0.0))
    q = -0.5 * (b + np.where(b >= 0, s, -s))
    r2 = np.where(q != 0, c / np.where(q != 0, q, 1.0), 0.0)
    out = np.empty((tc.shape[0], 2), dtype=complex)
    out[:, 0] = np.where(re, q, -0.5 * b + 0.5j * np.sqrt(np.where(re, 0.0, -disc)))
    out[:, 1] = np.where(re, r2, np.conj(out[:, 0]))
    return out


def test_top_roots_equal_the_complex_form_and_the_roots():
    # deg T = 2: the closed form written in real arithmetic is bitwise the
    # complex expression (every float, the signs of zeros included) on
    # random, huge, tiny, zero, signed-zero, nan, inf and double-root rows;
    # independent check: the roots against 40-digit mpmath (quadratic formula)
    import mpmath

    from analysis.polydelay import _top_roots

    rng = np.random.default_rng(3)
    n = 3000
    v = np.concatenate([rng.normal(size=n), rng.uniform(-2, 2, n) * 10.0 ** rng.integers(-30, 30, n)])
    tc = np.ones((2 * n, 3))
    tc[:, 1], tc[:, 2] = rng.permutation(v), rng.permutation(v)
    sp = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e308, -1e308, 5e-324, 1.0, -1.0, 0.25])
    g = np.array(np.meshgrid(sp, sp)).reshape(2, -1).T
    tc = np.concatenate([tc, np.column_stack([np.ones(len(g)), g])])
    tc[:40, 2] = tc[:40, 1] ** 2 / 4.0  # double roots (where exact)
    with np.errstate(all="ignore"):
        got, ref = _top_roots(tc, 2), _complex_form_roots(tc)
        disc = tc[:, 1] ** 2 - 4.0 * tc[:, 2]
        # blocks of real rows only and of complex (or nan) rows only take
        # their own shortcut in _top_roots: the same values
        blocks = [(got, ref)] + [(_top_roots(tc[k], 2), ref[k])
                                 for k in (disc >= 0, ~(disc >= 0))]
    for got_, ref_ in blocks:
        a, b = got_.view(np.float64), ref_.view(np.float64)
        assert np.array_equal(np.isnan(a), np.isnan(b))
        fin = ~np.isnan(a)
        assert np.array_equal(a[fin], b[fin]) and np.array_equal(np.signbit(a[fin]),
                                                                 np.signbit(b[fin]))
    assert all(x.shape[0] > 1000 for x, _ in blocks)
    with mpmath.workdps(40):
        for i in range(40, 440, 7):  # moderate, simple: both roots to 1e-14 of the larger
            bb, cc = mpmath.mpf(float(tc[i, 1])), mpmath.mpf(float(tc[i, 2]))
            s = mpmath.sqrt(bb * bb - 4 * cc)
            ex = sorted(((-bb + s) / 2, (-bb - s) / 2), key=lambda x: -abs(x))
            big = float(abs(ex[0]))
            for j in range(2):
                assert float(abs(mpmath.mpc(got[i, j].real, got[i, j].imag) - ex[j])) <= 1e-14 * big + 1e-300


def test_delay_line_radius_is_the_root_to_rounding():
    # the README rcm/human family z^45 (z^2 - z + t2) + b: the first pass
    # polishes T's outer root to convergence; its accepted radius equals the
    # modulus of the 50-digit root (mpmath Newton from it) to 4 ulps.  Three
    # fixed Newton steps, which the 1e-9 tolerance alone would accept, left
    # these cells up to 1e-11 off
    import mpmath

    t2 = np.geomspace(3e-5, 7e-3, 23)
    cv = np.column_stack([np.ones_like(t2), -np.ones_like(t2), t2, np.full_like(t2, 1e-3)])
    exps = np.array([47, 46, 45, 0])
    rho, z, ok, R, q = _delay_line_radius(cv, exps, 47, 1.1e-15)
    assert ok.sum() >= 15
    with mpmath.workdps(50):
        for i in np.flatnonzero(ok):
            w = mpmath.mpc(z[i].real, z[i].imag)
            c = [mpmath.mpf(float(x)) for x in cv[i]]
            for _ in range(8):
                w -= ((w * w + c[1] * w + c[2]) * w ** 45 + c[3]) / (
                    (2 * w + c[1]) * w ** 45 + 45 * (w * w + c[1] * w + c[2]) * w ** 44)
            assert abs(rho[i] - float(abs(w))) <= 4 * np.spacing(rho[i])
