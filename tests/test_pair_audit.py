"""Soundness of the pair intervals (analysis.polypair) on constructed families:
audit8's surviving mutants of ``_pair_table`` and ``_pair_cells``.

References: the roots of the exact polynomials ``c0 + b r`` (mpmath at 60
digits from the float inputs) and of the cells' own coefficients
(``numpy.roots`` of polynomials with chosen, well separated roots).
"""

import mpmath
import numpy as np

from analysis import polypair as _ppair
from analysis import polytable as _pt

_ND = 17  # above _DOM_MAX_DEGREE: the pair route's degrees (winding counts)


def _cubic_family(c0, r):
    """Family dict of ``p_b(z) = z^14 (c_0 z^3 + c_1 z^2 + c_2 z + c_3)``,
    ``c_j = c0_j + b r_j`` (columns: powers 17, 16, 15, 14)."""
    c0, r = np.asarray(c0, float), np.asarray(r, float)
    cols = np.arange(4)
    scale = np.abs(c0) + 3.0 * np.abs(r)
    allow = 64.0 * np.finfo(float).eps * scale
    var = [j for j in range(4) if r[j] != 0.0]
    piv = int(np.flatnonzero(r == 1.0)[0])
    allow[piv] = 0.0
    allow[r == 0.0] = 0.0
    return dict(c0=c0, r=r, cols=cols, exps=_ND - cols, nd=_ND, allow=allow, crel=0.0,
                piv=piv, check=[j for j in var if j != piv], _h=0.1)


def _exact_outside(c0, r, b, R):
    """Roots of the exact ``c0 + b r`` (60 digits) outside ``|z| = R``."""
    with mpmath.workdps(60):
        bv = mpmath.mpf(float(b))
        co = [mpmath.mpf(float(c0[j])) + bv * mpmath.mpf(float(r[j])) for j in range(4)]
        roots = mpmath.polyroots(co, maxsteps=400, extraprec=400)
        return sum(1 for z in roots if abs(z) > mpmath.mpf(float(R)))  # z^14: inside


def test_pair_table_counts_the_cells_slack_beyond_the_interval():
    # audit8's M5 (the box's slack and rounding dropped from _pair_table's
    # half-width): the cells of a pair interval are accepted for b up to half
    # the slack _BOX_SLACK max|b| beyond its ends (the table's lo and hi), so
    # the count must cover them.  A family whose third root moves fast with b
    # (b ~ 1e12, slack 0.5 in b): on [bl, bh] exactly two roots lie outside
    # R = 0.4, at bh + slack only one.  Every certified R must give exactly two
    # outside at both ends of the cells' range (60-digit roots); with the
    # slack dropped R = 0.4 is certified (M5: fails here)
    B, K = 1e12, 5e11
    t0 = 0.3
    q2, q1, q0 = -(1.8 + t0), 0.85 + 1.8 * t0, -0.85 * t0
    c0 = np.array([0.0, B * q2 + B * K, B * q1, B * q0])
    r = np.array([1.0, -K, 0.0, 0.0])
    fam = _cubic_family(c0, r)
    bl, bh = B, B + 0.145
    m2 = abs(0.9 + 0.2j)  # the pair at b = bl (node data: warm starts only)
    nd_arr = [np.zeros((1, 2), dtype=complex) for _ in range(11)]
    nd_arr[5] = np.full((1, 2), m2)
    nd_arr[6] = np.full((1, 2), 2 * 0.4 - m2)  # the first candidate R = 0.4
    nd_arr[7] = np.full((1, 2), 0.9 + 0j)
    nd_arr[8] = np.full((1, 2), 0.85 + 0j)
    nd_arr[5], nd_arr[6] = nd_arr[5].real, nd_arr[6].real
    tab = _ppair._pair_table(np.array([[bl, bh]]), nd_arr, np.array([0]), fam)
    eta = _pt._BOX_SLACK * max(abs(bl), abs(bh))
    lo, hi = bl - 0.5 * eta, bh + 0.5 * eta  # the cells' range (_certify_intervals)
    assert _exact_outside(c0, r, bl, 0.4) == 2 and _exact_outside(c0, r, bh, 0.4) == 2
    assert _exact_outside(c0, r, hi, 0.4) == 1  # R = 0.4 would be false there
    if tab["good"][0]:
        R = tab["pR"][0]
        for b in (lo, bl, 0.5 * (bl + bh), bh, hi):
            assert _exact_outside(c0, r, b, R) == 2, (b - B, R)


def _pair_cells_case():
    """p_b = z^14 (z^3 + b z^2 + (-2.39 - 1.8 b) z + 1.53 + 0.85 b): roots
    0.9 +- 0.2i and t = -1.8 - b; the pair interval b in [-2.3, -2.1] (t in
    [0.3, 0.5]) with R = 0.711 (exactly two roots outside)."""
    fam = _cubic_family([1.0, 0.0, -2.39, 1.53], [0.0, 1.0, -1.8, 0.85])
    tab = dict(pR=np.array([0.711]), lo=np.array([-2.3]), hi=np.array([-2.1]))
    return fam, tab


def _run_pair_cells(fam, tab, b, c15, c14, pair):
    m = b.size
    cs = [1.0, b, c15, c14]
    za = np.asarray(pair, complex)
    e = np.full(m, 1e-12)
    one, two = (za, np.abs(za), e), (za.conj(), np.abs(za), e)
    return _ppair._pair_cells(cs, b, np.zeros(m, dtype=np.int64), za.real, one, two, fam, tab)


def test_pair_cells_refuse_a_cell_outside_its_interval():
    # audit8's M7 (the b-range check dropped): a cell with b = -2.85 on the
    # family's fit, outside the pair interval: its polynomial z^14 (z - 1.05)
    # (z^2 - 1.8 z + 0.85) has the pair 0.9 +- 0.2i outside R, whose discs are
    # valid, and the real root 1.05 > 1 (numpy.roots): rho = 1.05, unstable.
    # The interval's count does not hold there; accepting the pair (M7) gives
    # rho 0.922: a false stable.  The cell b = -2.2 inside is accepted
    fam, tab = _pair_cells_case()
    b = np.array([-2.2, -2.85])
    c15, c14 = -2.39 - 1.8 * b, 1.53 + 0.85 * b
    rho, ok, _, _ = _run_pair_cells(fam, tab, b, c15, c14, [0.9 + 0.2j, 0.9 + 0.2j])
    truth = [max(abs(np.roots(np.concatenate([[1.0, bi, c, d], np.zeros(14)]))))
             for bi, c, d in zip(b, c15, c14)]
    np.testing.assert_allclose(truth, [abs(0.9 + 0.2j), 1.05], rtol=1e-12)
    assert ok[0] and abs(rho[0] - truth[0]) <= 1e-12
    assert not ok[1]


def test_pair_cells_refuse_a_cell_off_the_family_fit():
    # audit8's M8 (the affine-fit check dropped): a cell inside the interval
    # (b = -2.2) whose other coefficients are not the fit's: z^14 (z - 1.05)
    # (z^2 - 1.15 z + 0.690625), roots 1.05 and 0.575 +- 0.6i (modulus 0.831
    # > R).  The pair's discs are valid, but the count was made for the fit's
    # polynomials, not this one: rho = 1.05 (numpy.roots), unstable; accepting
    # the pair (M8) gives 0.831, a false stable
    fam, tab = _pair_cells_case()
    b = np.array([-2.2])
    c15, c14 = np.array([1.898125]), np.array([-0.72515625])
    roots = np.roots(np.concatenate([[1.0, b[0], c15[0], c14[0]], np.zeros(14)]))
    assert abs(max(abs(roots)) - 1.05) <= 1e-12
    assert min(abs(roots - (0.575 + 0.6j))) <= 1e-12
    rho, ok, _, _ = _run_pair_cells(fam, tab, b, c15, c14, [0.575 + 0.6j])
    assert not ok[0]
