"""Tests of the table route's node roots (analysis.polyaberth, analysis.polytable): the scaled
companion eigenvalues, Aberth's reciprocal sums in real arithmetic, and the
other-side start of a node where a real dominant pair turns complex.

References: polynomials built at 40 digits (mpmath) from chosen roots, sums
of reciprocals at 40 digits, and numpy.roots of the polynomials built here.
"""

import mpmath
import numpy as np
import pytest

from analysis import polyaberth as _pab
from analysis import polychunk as _pch
from analysis import polyfamily as _pfam
from analysis import polypair as _ppair
from analysis import polytable as _pt


def _poly_from_roots(roots):
    """Monic coefficients (highest power first) of prod (z - r), built at 40
    digits and rounded once to doubles."""
    with mpmath.workdps(40):
        c = [mpmath.mpf(1)]
        for r in roots:
            rr = mpmath.mpc(float(r.real), float(r.imag))
            c = [a - rr * b for a, b in zip(c + [0], [0] + c)]
        return np.array([float(mpmath.re(x)) for x in c])


def _matched_error(z, roots):
    """Largest relative distance from each chosen root to its nearest
    computed root, and whether that nearest-root map is one-to-one."""
    near = np.array([np.argmin(np.abs(z - r)) for r in roots])
    err = max(float(np.abs(z[j] - r) / abs(r)) for j, r in zip(near, roots))
    return err, np.unique(near).size == roots.size


def test_scaled_companion_roots_of_a_long_delay_line_scale():
    # degree 47, every root in the annulus 0.18 < |z| < 0.28 (the human delay
    # line's scale: coefficients from 1 down to ~1e-31).  The companion
    # matrices as they are lose every digit (measured: 0.24-0.51 relative on
    # these three); scaled by 2**k, the chosen roots to 1e-6 (the rounded
    # polynomial's own roots differ from them by its conditioning, <= 2e-8
    # here)
    rng = np.random.default_rng(3)
    nd = 47
    rows, chosen = [], []
    for _ in range(3):
        th = rng.uniform(0.1, np.pi - 0.1, 22)
        u = 0.23 * rng.uniform(0.8, 1.2, 22) * np.exp(1j * th)
        roots = np.concatenate([u, u.conj(), 0.23 * rng.uniform(-1.2, 1.2, 3)])
        rows.append(_poly_from_roots(roots))
        chosen.append(roots)
    cv = np.array(rows)
    assert np.abs(cv).min() < 1e-30
    z = _pab._scaled_roots(cv, np.arange(nd + 1), nd)
    for zi, roots in zip(z, chosen):
        err, onto = _matched_error(zi, roots)
        assert onto and err <= 1e-6


def test_scaled_roots_keep_unit_scale_where_the_constant_vanishes():
    # a row whose lowest coefficient is 0 (root z = 0): log2(0) gives no
    # scale, the row keeps s = 1; the other row is scaled; both rows' roots
    # equal numpy.roots of their polynomials
    nd = 13
    u = np.exp(1j * np.pi * (np.arange(6) + 0.5) / 6.5)  # 6 pairs and -1 on a circle
    ring = np.concatenate([u, u.conj(), [-1.0]])
    a = _poly_from_roots(np.concatenate([0.5 * ring[:12], [0.0]]))
    b = _poly_from_roots(0.01 * ring)
    a[-1] = 0.0
    cv = np.array([a, b])
    z = _pab._scaled_roots(cv, np.arange(nd + 1), nd)
    for zi, c in zip(z, cv):
        ref = np.roots(c)
        err = max(float(np.min(np.abs(zi - r))) / max(abs(r), 1e-3) for r in ref)
        assert np.all(np.isfinite(zi)) and err <= 1e-6


def test_reciprocal_sums_against_40_digit_sums():
    # s_i = sum_{j != i} 1 / (z_i - z_j) in real arithmetic (G = 1/|d|^2 and a
    # batched product) against the sums at 40 digits, on random rows with a
    # close pair (1e-7 apart) and a conjugate pair: within 1e-12 of
    # sum_j 1/|z_i - z_j| times |z_i| / min_j |z_i - z_j| (the cancellation
    # the docstring names)
    rng = np.random.default_rng(2)
    z = rng.standard_normal((6, 17)) + 1j * rng.standard_normal((6, 17))
    z[0, 5] = z[0, 3] + 1e-7 * (1 + 1j)
    z[1, 4] = np.conj(z[1, 2])
    s = _pab._reciprocal_sums(z)
    with mpmath.workdps(40):
        for i in range(z.shape[0]):
            for k in range(z.shape[1]):
                zk = mpmath.mpc(z[i, k].real, z[i, k].imag)
                ref = mpmath.fsum(1 / (zk - mpmath.mpc(w.real, w.imag))
                                  for j, w in enumerate(z[i]) if j != k)
                d = np.abs(z[i, k] - np.delete(z[i], k))
                allow = 1e-12 * np.sum(1.0 / d) * max(1.0, abs(z[i, k]) / d.min())
                assert abs(complex(ref) - s[i, k]) <= allow


def _pair_family(nd_q=12, ring_only=False):
    """p_b(z) = (z^2 - 1.6 z + 0.64 + b) q(z): the pair 0.8 +- sqrt(-b), real
    for b < 0 and complex for b > 0, over a fixed q (roots 0.5 and a ring at
    0.2, as a delay line's); affine in
    b (``c0`` the coefficients at b = 0, ``r`` those of q shifted by 2)."""
    h = nd_q // 2 if ring_only else (nd_q - 2) // 2  # a ring of pairs at 0.2
    u = 0.2 * np.exp(1j * np.pi * (np.arange(h) + 0.5) / (h + 0.5))
    extra = [] if ring_only else [0.5, -0.2]  # and real roots 0.5 and -0.2
    q = _poly_from_roots(np.concatenate([u, u.conj(), extra]))
    c0 = np.convolve([1.0, -1.6, 0.64], q)
    r = np.concatenate([[0.0, 0.0], q])
    nd = c0.size - 1
    cols = np.arange(nd + 1)
    return dict(c0=c0, r=r, cols=cols, exps=nd - cols, nd=nd)


def test_family_roots_take_the_other_side_where_the_pair_turns_real():
    # the nodes at b = -0.0025 (real pair 0.85, 0.75) and next to it from the
    # roots at b = +0.01 (complex pair): Aberth's iterates from a conjugate
    # pair stay conjugate and do not converge; the roots at b = -0.01 (the
    # other side) do.  Every root equals numpy.roots of p_b; no companion
    # solve was needed.  (3 rows: from _RETRY_MIN_ROWS + 1 rows left the
    # other side is tried; fewer take companion roots at once)
    fam = _pair_family()
    assert fam["nd"] >= _pab._ABERTH_MIN_DEGREE
    b = np.array([-0.0025, -0.0024, -0.0026])
    assert b.size > _pab._RETRY_MIN_ROWS

    def roots_at(bv):
        return np.roots(fam["c0"] + bv * fam["r"])[None, :]

    start = np.repeat(roots_at(0.01), b.size, axis=0)
    other = np.repeat(roots_at(-0.01), b.size, axis=0)
    _, conv = _pab._aberth(fam["c0"][None, :] + b[:, None] * fam["r"][None, :], fam["exps"],
                           start)
    assert not conv.any()  # the case the other side is for
    calls = []
    orig = _pab._scaled_roots
    try:
        _pab._scaled_roots = lambda *a: calls.append(a) or orig(*a)
        z = _pab._family_roots(fam, b, start, other)
    finally:
        _pab._scaled_roots = orig
    assert not calls
    for i, bv in enumerate(b):
        ref = roots_at(bv)[0]
        assert max(float(np.min(np.abs(z[i] - r))) for r in ref) <= 1e-12
    top = np.sort(np.abs(z[0]))[-2:]
    np.testing.assert_allclose(top, [0.75, 0.85], rtol=1e-12)


def test_outer_aberth_converged_rows_hold_the_outer_roots():
    # the table's node roots above degree 24 (analysis.polyaberth._aberth_outer:
    # the 8 outermost iterated, the others fixed, then one Newton step) from
    # the roots of a neighbouring delay line (coefficients scaled by 1e-3 ..
    # 3): where a row is reported converged, its 3 outermost moduli equal
    # the companion eigenvalues' (reference) to 1e-9.  A start whose inner
    # part holds a root that grew past the outer ones must be reported not
    # converged: with the fixed roots' final check dropped, 8 of these 120
    # rows are falsely converged (measured); the near starts (1e-3, 3e-2)
    # converge as with every root iterated (49 of 52, measured)
    from analysis.polystab import _companion_roots
    from test_polydelay import _delay_lines

    rng = np.random.default_rng(5)
    cv, exps, nd, roots = _delay_lines(rng, 120, 40)
    assert nd >= _pab._OUTER_MIN_DEGREE
    scale = rng.choice([1e-3, 3e-2, 0.3, 1.0, 3.0], (cv.shape[0], 1))
    cv2 = cv.copy()
    cv2[:, 1:] *= 1.0 + scale
    ref = _companion_roots(cv2, nd - exps, nd)
    z, conv = _pab._aberth_outer(cv2, exps, roots)
    top = np.sort(np.abs(z), axis=1)[:, -3:]
    top_ref = np.sort(np.abs(ref), axis=1)[:, -3:]
    np.testing.assert_allclose(top[conv], top_ref[conv], rtol=1e-9)
    near = scale[:, 0] <= 3e-2
    assert conv[near].mean() >= 0.9


@pytest.mark.parametrize("name", ["_aberth", "_aberth_outer"])
def test_aberth_converges_where_a_conjugate_pair_is_the_third_and_fourth_root(name):
    # degree 30: roots 0.95, 0.41, a pair at 0.336 and a ring of 26 at ~0.28
    # (the README path/human table's node 27 has this order: its row never
    # converged, the pair's iterates' moduli differing in the last bits left
    # one of the two below the top set and above its threshold).  Starts: the
    # roots 2% off, the pair's members a few ulps apart in modulus.  Every row
    # converges (with no tie width, _TIE = 0, some of these 20 rows do not:
    # 12 of 40 with _aberth_outer, measured) and its 3 outer moduli equal the chosen
    # roots' (the polynomial built at 40 digits) to 1e-9
    fn = getattr(_pab, name)
    rng = np.random.default_rng(3)
    top_ref = np.array([0.95, 0.41, 0.336])
    for t in range(20):
        ring = (0.28 * rng.uniform(0.95, 1.0, 13)
                * np.exp(1j * np.pi * (np.arange(13) + rng.uniform(0.2, 0.8)) / 13.5))
        pair = 0.336 * np.exp(1j * rng.uniform(0.3, 2.5))
        roots = np.concatenate([[0.95, 0.41, pair, np.conj(pair)], ring, ring.conj()])
        c = _poly_from_roots(roots)
        start = np.roots(_poly_from_roots(roots * np.exp(rng.uniform(-0.02, 0.02))))
        k = np.argsort(-np.abs(start))[2:4]
        start[k[1]] = np.conj(start[k[0]]) * (1.0 - 4e-16 * (t % 5))
        z, conv = fn(c[None, :], np.arange(c.size - 1, -1, -1), start[None, :])
        assert conv[0], t
        top = np.sort(np.abs(z[0]))[::-1][[0, 1, 2]]
        np.testing.assert_allclose(top, top_ref, rtol=1e-9)


def test_dominant_slope_against_a_central_difference():
    # dz/du of the dominant root, u = asinh(b / b_scale): against the central
    # difference of numpy.roots' dominant root at u +- 1e-6 (complex pair,
    # b > 0, and real root, b < 0, of the pair family)
    fam = dict(_pair_family(), b_scale=0.01)
    u = np.array([np.arcsinh(0.02 / 0.01), np.arcsinh(-0.02 / 0.01)])
    b = fam["b_scale"] * np.sinh(u)

    def dom(bv):
        r = np.roots(fam["c0"] + bv * fam["r"])
        r = r[np.argmax(np.abs(r) + 1e-9 * r.imag)]  # the upper one of a pair
        return r

    z = np.array([dom(bv) for bv in b])
    s = _pt._dominant_slope(fam, z, u, b)
    du = 1e-6
    fd = np.array([(dom(fam["b_scale"] * np.sinh(ui + du))
                    - dom(fam["b_scale"] * np.sinh(ui - du))) / (2 * du) for ui in u])
    np.testing.assert_allclose(s, fd, rtol=1e-6)


def test_hermite_terms_are_zero_off_the_certified_intervals():
    # the cubic start's terms a = m0 - D, c = m1 - D; zero (the linear start)
    # where the interval is not certified or a slope is not finite
    good = np.array([True, False, True])
    z0 = np.array([1.0, 1.0, 1.0]) + 0j
    z1 = np.array([2.0, 2.0, 2.0]) + 0j
    s0 = np.array([3.0, 3.0, np.inf]) + 0j
    s1 = np.array([5.0, 5.0, 5.0]) + 0j
    a, c = _pt._hermite_terms(good, z0, z1, s0, s1, 0.5)
    np.testing.assert_array_equal(a, [0.5, 0.0, 0.0])  # 3 * 0.5 - 1
    np.testing.assert_array_equal(c, [1.5, 0.0, 0.0])  # 5 * 0.5 - 1


def _closed_form_radius(b):
    """Spectral radius of the ring-only pair family: 0.8 + sqrt(-b) for b <
    0, sqrt(0.64 + b) for b > 0 (the ring of q at 0.2 is smaller)."""
    return np.where(b < 0, 0.8 + np.sqrt(np.abs(b)), np.sqrt(0.64 + b))


def _family_table(fam, b):
    """The family dict the dispatcher builds (analysis.polytable's fit) and
    its table, for the coefficient rows ``c0 + b r``."""
    from analysis import polyradius as _pr

    co = fam["c0"][None, :] + b[:, None] * fam["r"][None, :]
    stats = _pfam._column_stats(None, co)
    cols = np.arange(co.shape[1])
    f = _pfam._one_parameter_family(stats, cols, fam["nd"], lambda i: co)
    f["crel"] = 0.0
    return co, f, _pr._dominant_table(f)


def test_table_start_is_cubic_above_degree_16():
    # degree 20: the table's warm start on its certified intervals against
    # the closed-form dominant root (b < 0: 0.8 + sqrt(-b), real; b > 0: 0.8
    # + i sqrt(b)), relative error <= 1e-6 (measured: median 2e-9, largest
    # 1.4e-7; the linear start between the same nodes: 1.2e-5, 8.5e-5)
    fam = _pair_family(18, ring_only=True)
    b = np.concatenate([-np.geomspace(1e-2, 0.05, 150), np.geomspace(1e-2, 0.05, 150)])
    co, f, tab = _family_table(fam, b)
    assert f["nd"] > _pt._DOM_MAX_DEGREE
    bf = co[:, f["piv"]]
    z, j = _pch._table_start(bf, f, tab)
    good = tab["good"][j]
    assert good.mean() > 0.5
    ref = np.where(b < 0, 0.8 + np.sqrt(np.abs(b)), 0.8 + 1j * np.sqrt(np.abs(b)))
    err = np.abs(z - ref) / np.abs(ref)
    assert np.all(err[good] <= 1e-6)


def test_table_route_radii_of_a_degree_20_pair_family_against_the_closed_form():
    # p_b = (z^2 - 1.6 z + 0.64 + b) q(z), degree 20 (> 16: the cubic warm
    # start and 2 Newton steps, up to 4 where the next is not at the rounding
    # level): on 400 cells with 1e-2 <= |b| <= 0.05 every radius within
    # 1e-13 of the closed form, none fell back
    from analysis import polyradius as _pr

    fam = _pair_family(18, ring_only=True)
    b = np.concatenate([-np.geomspace(1e-2, 0.05, 200), np.geomspace(1e-2, 0.05, 200)])
    co = fam["c0"][None, :] + b[:, None] * fam["r"][None, :]
    rho, nfb, route = _pr._radius_of_coefficients(lambda ix: co[ix], (b.size,), 4096)[:3]
    assert route == "dominant" and nfb == 0
    np.testing.assert_allclose(rho, _closed_form_radius(b), rtol=0, atol=1e-13)


def test_magnitude_bounds_hold_against_exact_sums():
    # analysis.polychunk._magnitude_table: per bin of a table interval, bounds
    # of S(a) = sum |c_k| a^e_k and S'(a) for every cell the interval accepts
    # (b in [lo, hi], the computed fit within allow) at a <= A.  Reference:
    # the sums in exact rational arithmetic (fractions) of the cells' float
    # coefficients, for cells at the interval's ends with every varying
    # coefficient 0.999 allow off the fit, away from zero (the largest sums
    # the checks let through), at a = A and 0.999 A.  With the allowance left
    # out of the bound (C_k without allow_k), the same cells exceed it
    from fractions import Fraction

    fam = _pair_family(18, ring_only=True)
    b = np.concatenate([-np.geomspace(1e-2, 0.05, 40), np.geomspace(1e-2, 0.05, 40)])
    _, f, tab = _family_table(fam, b)
    vary = [k for k in range(f["c0"].size) if f["r"][k] != 0.0 and k != f["piv"]]
    assert len(vary) >= 10
    allow = np.zeros(f["c0"].size)
    allow[vary] = 1e-7 * (np.abs(f["c0"][vary]) + np.abs(f["r"][vary]))
    f = dict(f, allow=allow)
    A, S, dS = _pch._magnitude_table(f, tab)
    Q = _pch._MAG_BINS
    exps = [int(e) for e in f["exps"]]

    def exact(c, a):
        a = Fraction(float(a))
        s = sum(abs(Fraction(float(ck))) * a ** e for ck, e in zip(c, exps))
        ds = sum(e * abs(Fraction(float(ck))) * a ** (e - 1) for ck, e in zip(c, exps) if e)
        return s, ds

    checked = lost = 0
    for jj in range(0, tab["zl"].size, 7):
        for bv in (tab["lo"][jj], tab["hi"][jj]):
            c = f["c0"] + bv * f["r"]  # fl(c0 + fl(b r)), as the fit check forms it
            c[f["piv"]] = bv
            for k in vary:
                c[k] = c[k] + np.copysign(0.999 * allow[k], c[k])
                assert abs(c[k] - (f["c0"][k] + bv * f["r"][k])) <= allow[k]
            for q in (0, Q - 1):
                i = jj * Q + q
                for a in (A[i], 0.999 * A[i]):
                    s, ds = exact(c, a)
                    assert s <= Fraction(float(S[i])) and ds <= Fraction(float(dS[i]))
                    checked += 1
    assert checked >= 30
    # a cell above its bin's A takes its own sums (not below the exact ones)
    i = 3 * Q
    c = f["c0"] + tab["hi"][3] * f["r"]
    c[f["piv"]] = tab["hi"][3]
    cs = [np.array([ck]) for ck in c]
    for az in (A[i] * 1.01, A[i] * 1.3):
        Sx, dSx = _pch._magnitude_sums(np.array([az]), cs, f["exps"], np.array([i]), A, S, dS)
        s, ds = exact(c, az)
        assert s <= Fraction(float(Sx[0])) * (1 + Fraction(1, 10**12))
        assert ds <= Fraction(float(dSx[0])) * (1 + Fraction(1, 10**12))
    # the allowance left out: the bound falls below the exact sums
    f0 = dict(f, allow=np.zeros_like(allow))
    A0, S0, dS0 = _pch._magnitude_table(f0, tab)
    for jj in range(0, tab["zl"].size, 7):
        bv = tab["hi"][jj]
        c = f["c0"] + bv * f["r"]
        c[f["piv"]] = bv
        for k in vary:
            c[k] = c[k] + np.copysign(0.999 * allow[k], c[k])
        s, _ = exact(c, A0[jj * Q])
        lost += s > Fraction(float(S0[jj * Q]))
    assert lost >= 5


def test_taylor_disc_of_one_step_from_a_far_start_holds_the_root():
    # the table route's disc above degree 16 (_newton_taylor: Taylor's bound
    # about the new iterate, no evaluation there): one Newton step from
    # starts 1e-6 (relative) off the closed-form dominant root of the degree-20
    # pair family, so the step's own term (|Delta|^2 |p''| / 2) and not the
    # rounding sets the disc: every disc holds the root and is finite; three
    # steps from the same starts give discs at the rounding level
    fam = _pair_family(18, ring_only=True)
    b = np.concatenate([-np.geomspace(1e-2, 0.05, 40), np.geomspace(1e-2, 0.05, 40)])
    co, f, _ = _family_table(fam, b)
    cs = _pfam._columns(co[:, f["cols"]], f)
    ref = np.where(b < 0, 0.8 + np.sqrt(np.abs(b)), 0.8 + 1j * np.sqrt(np.abs(b)))
    rng = np.random.default_rng(4)
    z0 = ref * (1 + 1e-6 * np.exp(2j * np.pi * rng.random(b.size)))
    z, rho, e, _, s2 = _pch._newton_taylor(z0, cs, f, 1)
    err = np.abs(z - ref)
    assert np.all(np.isfinite(e)) and np.all(err <= e)
    # set by the step (measured: median 5.7e-8, the error 1.8e-11), not the
    # rounding (~1e-11 here)
    assert np.all(e < 1e-6) and np.all(e > 1e-9)
    z2, _, e2, s1, _ = _pch._newton_taylor(z0, cs, f, 3)
    assert np.all(np.abs(z2 - ref) <= e2) and np.all(e2 <= 1e-10)
    np.testing.assert_array_equal(s1 > 0, True)


def test_pair_intervals_of_a_pair_that_turns_complex_against_the_closed_form():
    # p_b = (z^2 - 1.6 z + 0.64 + b) q(z), degree 20, b from -0.05 to 0.05:
    # the dominant pair is real (0.8 +- sqrt(-b)) for b < 0 and complex for
    # b > 0; the base intervals holding the change take the pair certificate
    # (two roots outside R: _pair_table) instead of refinement, and their
    # cells both roots of the pair (_pair_cells).  Every radius within 1e-13
    # of the closed form, none fell back; the pair count against numpy.roots
    # at every cell of a pair interval: exactly nd - 2 roots inside R
    from analysis import polyradius as _pr

    fam = _pair_family(18, ring_only=True)
    b = np.linspace(-0.05, 0.05, 400)
    co, f, tab = _family_table(fam, b)
    assert tab["pgood"] is not None and tab["pgood"].sum() >= 2
    assert tab["n_nodes"] == _pt._TABLE_BASE + 1  # nothing refined
    rho, nfb, route = _pr._radius_of_coefficients(lambda ix: co[ix], (b.size,), 4096)[:3]
    assert route == "dominant" and nfb == 0
    np.testing.assert_allclose(rho, _closed_form_radius(b), rtol=0, atol=1e-13)
    _, j = _pch._table_start(co[:, f["piv"]], f, tab)
    inpair = np.flatnonzero(tab["pgood"][j])
    assert inpair.size >= 10 and (b[inpair] < 0).any() and (b[inpair] > 0).any()
    for i in inpair:
        r = np.abs(np.roots(co[i]))
        assert np.sum(r < tab["pR"][j[i]]) == f["nd"] - 2


def test_pair_acceptance_conditions():
    # _pair_accept against the theorem's conditions (exactly two roots
    # outside R): a complex disc clear of the real axis proves the pair with
    # its mirror; two real discs must be disjoint (two iterates on one root
    # prove nothing) and outside R; a disc wider than the tolerance does not
    # decide
    R = np.full(5, 0.5)
    za = np.array([0.8 + 0.1j, 0.9, 0.9, 0.9, 0.45, 0.5 + 1e-12])
    zb = np.array([0.8 - 0.1j, 0.7, 0.9, 0.7, 0.7, 0.7])
    R = np.full(za.size, 0.5)
    e = np.full(za.size, 1e-12)
    ea = e.copy()
    ea[5] = 2e-12  # the disc about 0.5 + 1e-12 reaches below R
    rho, ok, z, ee = _ppair._pair_accept(za, np.abs(za), ea, zb, np.abs(zb), e, R, 1e-9)
    np.testing.assert_array_equal(ok, [True, True, False, True, False, False])
    np.testing.assert_allclose(rho[:2], [abs(0.8 + 0.1j), 0.9])
    wide = np.full(za.size, 1e-9)  # 2 e > tol
    _, ok2, _, _ = _ppair._pair_accept(za, np.abs(za), wide, zb, np.abs(zb), wide, R, 1e-9)
    assert not ok2.any()


def test_pair_acceptance_needs_both_roots_outside_and_a_disc_clear_of_its_mirror():
    # the theorem of _pair_cells, cases the test above leaves open (audit8's
    # mutants: both survived the three pair test files): (0) one real disc
    # outside R and the other iterate inside: one root outside is proved, not
    # two, so not accepted (the other root outside R is unknown); (1) a disc
    # outside R whose centre is off the real axis by less than its radius and
    # the other iterate inside R: the disc may hold one real root only (it
    # meets its mirror image), so not accepted; (2) the same iterate with its
    # imaginary part above the radius: the disc and its mirror hold two
    # roots, accepted with rho = |z|.  Reference: the conditions as stated.
    za = np.array([0.9, 0.9 + 5e-13j, 0.9 + 5e-12j])
    zb = np.array([0.3, 0.3, 0.3])
    R = np.full(za.size, 0.5)
    e = np.full(za.size, 1e-12)
    rho, ok, z, ee = _ppair._pair_accept(za, np.abs(za), e, zb, np.abs(zb), e, R, 1e-9)
    np.testing.assert_array_equal(ok, [False, False, True])
    assert rho[2] == abs(0.9 + 5e-12j) and ee[2] == 1e-12
    # the same with the roles of the two iterates swapped
    _, ok2, _, _ = _ppair._pair_accept(zb, np.abs(zb), e, za, np.abs(za), e, R, 1e-9)
    np.testing.assert_array_equal(ok2, [False, False, True])


def test_nodes_route_certifies_long_delay_cells_from_their_own_roots(monkeypatch):
    # path/human with a 24-tick operator delay (camera 10 ticks, servo delay 2
    # ticks): on a 6 x 6 grid of operator gain x k_d the nodes route left 18
    # cells to the eigenvalue fallback; the cluster certificate from each
    # cell's own companion roots (analysis.polynodes._own_roots_stage)
    # decides all of them.  Reference: numpy.linalg.eigvals of the closed-loop
    # matrices (method="eigvals"): the same side of 1 everywhere, within 1e-9
    from analysis import polynodes as _pn
    from analysis import spectral as _sp
    from models.params import paper_design

    p = dict(paper_design("path", "human"), force=2.0, servo_delay=2 / 300.0,
             sensor_latency=0.0, c_tau=0.10567346288253301, human_delay=0.08)
    p.pop("k_d")
    p.pop("human_gain")
    kw = dict(p, human_gain=np.geomspace(70.237, 518.99, 30)[::5][None, :],
              k_d=np.linspace(0.0, 0.9, 30)[::5][:, None])
    rho, _, note, nfb = _sp._spectral_radius("path", "human", method="polynomial", **kw)
    ref = _sp._spectral_radius("path", "human", method="eigvals", **kw)[0]
    assert nfb == 0
    assert np.all((rho < 1) == (ref < 1))
    np.testing.assert_allclose(rho, ref, rtol=0, atol=1e-9)
    # without the stage these cells fall back (the case it is for)
    monkeypatch.setattr(_pn, "_own_roots_stage", lambda pos, cv, *a: (pos, cv))
    assert _sp._spectral_radius("path", "human", method="polynomial", **kw)[3] >= 10


def test_own_roots_are_not_tried_where_the_rounding_floor_exceeds_the_tolerance(monkeypatch):
    # the README path/human map's one fallback cell (force 1.5503 N, k_d
    # 0.050251): its dominant pair 0.642742 +- 0.002715i is nearly double,
    # the disc's rounding part 2 nd gamma S / |p'| is 1.3e-9 > 1e-9, so no
    # inclusion disc can be accepted and the own-roots attempt is skipped;
    # the same cell with the tolerance 1e-8 is tried and certified (its
    # radius against 40-digit Newton from its companion root of largest
    # modulus)
    from analysis import polynodes as _pn
    from analysis import spectral as _sp
    from models.params import paper_design

    p = paper_design("path", "human")
    tim = {k: p[k] for k in ("servo_period", "servo_delay", "sensor_period",
                             "sensor_latency")}
    rest = {k: v for k, v in p.items() if k not in tim}
    rest.update(force=1.550251256281407, k_d=0.05025125628140704)
    c = np.asarray(_sp._coefficients("path", "human", tim, rest)[0], float).ravel()
    cols = np.flatnonzero(c)
    nd = int(cols[-1])
    cv = c[cols][None, :]
    exps = nd - cols
    roots = _pab._scaled_roots(cv, cols, nd)[0]
    z = roots[np.argmax(np.abs(roots))]
    assert abs(z.imag) < 0.003 < abs(z)
    tried = []
    orig = _pn._own_roots_stage
    monkeypatch.setattr(_pn, "_own_roots_stage",
                        lambda pos, *a: tried.append(pos.size) or orig(pos, *a))
    rho, ok = _pn._own_roots_cells(cv, cols, exps, nd, 0.0, np.array([z]))
    assert not tried and not ok[0]
    rho, ok = _pn._own_roots_cells(cv, cols, exps, nd, 0.0, np.array([z]), tol=1e-8)
    assert tried == [1] and ok[0]
    with mpmath.workdps(40):
        co = [mpmath.mpf(float(x)) for x in c[: nd + 1]]
        dco = [a * (nd - k) for k, a in enumerate(co[:-1])]
        w = mpmath.mpc(z.real, z.imag)
        for _ in range(60):
            w = w - mpmath.polyval(co, w) / mpmath.polyval(dco, w)
        assert abs(rho[0] - float(abs(w))) <= 0.5e-8


def test_table_route_certifies_its_last_cells_from_their_own_roots(monkeypatch):
    # a random path/human design of the table route (operator delay 18
    # ticks, gain 1216, camera 1 tick, servo delay 3 ticks, c_tau 0.771): 11 x
    # 13 cells of k_d x force, of which the table without its pair intervals,
    # the rescue and the pair cluster left 5 to the eigenvalue fallback; the
    # cluster certificate from their own roots decides them, and the pair
    # intervals decide them before.  Reference: numpy.linalg.eigvals of the
    # closed-loop matrices (method="eigvals"): the same side of 1, within 1e-9
    from analysis import polyradius as _pr
    from analysis import spectral as _sp
    from models.params import paper_design

    p = dict(paper_design("path", "human"), servo_delay=0.01, sensor_period=1 / 300.0,
             sensor_latency=0.0, c_tau=0.7712028935913315, human_gain=1215.9430635329832,
             human_delay=0.06)
    p.pop("k_d")
    p.pop("force")
    kw = dict(p, force=(1.4623468621 * np.exp(np.linspace(-1.0, 1.0, 13)))[None, :],
              k_d=np.linspace(0.0, 0.3, 11)[:, None])
    ref = _sp._spectral_radius("path", "human", method="eigvals", **kw)[0]
    refused = (lambda cv, *a, **k: (np.full(cv.shape[0], np.nan),
                                    np.zeros(cv.shape[0], dtype=bool)))
    # the pair intervals (_pair_table, _pair_cells) decide these cells before
    # the rescue: no fallback with the own-roots stage refused
    with monkeypatch.context() as mp:
        mp.setattr(_pr, "_own_roots_cells", refused)
        rho, _, note, nfb = _sp._spectral_radius("path", "human", method="polynomial", **kw)
    assert "dominant root (Newton + Schur-Cohn interval" in note and nfb == 0
    assert np.all((rho < 1) == (ref < 1))
    np.testing.assert_allclose(rho, ref, rtol=0, atol=1e-9)
    # without the pair intervals, the own-roots stage decides them
    orig = _ppair._pair_table

    def no_pair(*a):
        out = orig(*a)
        out["good"][:] = False
        return out

    monkeypatch.setattr(_ppair, "_pair_table", no_pair)  # polytable imports it at call time
    rho, _, note, nfb = _sp._spectral_radius("path", "human", method="polynomial", **kw)
    assert nfb == 0 and np.all((rho < 1) == (ref < 1))
    np.testing.assert_allclose(rho, ref, rtol=0, atol=1e-9)
    monkeypatch.setattr(_pr, "_own_roots_cells", refused)
    assert _sp._spectral_radius("path", "human", method="polynomial", **kw)[3] >= 3
