r"""Certified dominant root of long delay lines ``z^e T(z) + B(z)``, by Rouche.

The human loops' characteristic polynomials are long delay lines: a top
part ``T`` of low degree ``dT`` (the fixture and the servo; monic) above a
gap of the exponents, and a tail ``B`` of degree below ``e`` (the human
delay: for the N = 1 loops a single constant ``c_0``):

.. math:: p(z) = z^e T(z) + B(z), \qquad \deg B < e.

Rouche's theorem on the circle ``|z| = R`` against ``z^e T``: when every
polynomial of the box of ``p`` (the coefficients with their rounding
allowance ``dev_j = gamma |c_j|``, ``gamma = 10 (nd + 1) eps + crel``) has

.. math:: \sum_j (|b_j| + dev_j) R^{j} < R^e \Big(\prod_i \big(|R - |r_i|| -
          \delta_i\big) - \sum_j dev^T_j R^j\Big)

(``r_i`` the computed roots of ``T``, ``delta_i`` the radii of their
Newton inclusion discs, pairwise disjoint so that each holds exactly one
root of ``T``; ``prod_i |R - |rho_i||`` is a lower bound of ``|T|`` on the
circle for the monic ``T`` with exact roots ``rho_i``), then ``p`` has
exactly ``e + n_T(R)`` zeros inside the circle, ``n_T(R)`` the number of
``T``'s discs inside it (each factor positive: no disc meets the circle).
No sample of the circle is taken: the bound costs a few flops a cell,
against an FFT of ``K >= 4 (nd + 1)`` samples for the argument principle
(:func:`analysis.popstab._unit_circle_count`).

The first pass of :func:`analysis.polyradius._radius_nodes` on grids
(:func:`_delay_line_radius`): every cell polishes the roots of its own
``T`` as roots of ``p`` (Newton, :func:`analysis.polycluster._polish`,
with the inclusion discs), and the discs of the ``q`` roots that lie
outside a circle ``R`` where the inequality above holds (so that exactly
``q`` roots lie outside it) hold one root each; then ``rho = max |z|`` to
the discs' radius (accepted when ``2 e <= 1e-9 max(1, rho)``, the other
routes' tolerance).  This decides the cells whose dominant roots are
``T``'s (the cone's loop outside the delay ring: 85 % of the README
rcm/human map); the others (a root of the delay ring dominant, or the ring
close to ``T``'s root) are left to the ring stage, the cluster stage and
the nodes (:mod:`analysis.polynodes`), whose circle count
(:func:`analysis.polycluster._count_inside`) takes the crossings count of
the delay ring (:func:`analysis.polyring._ring_count`, for a constant
tail; its names and :func:`analysis.polyring.ring_starts` stay importable
from here) and :func:`_rouche_top_count`.

References: P. Henrici, Applied and Computational Complex Analysis I
(1974), Thm. 4.10b (Rouche) and 6.4e (inclusion discs).
"""

from __future__ import annotations

import numpy as np

from . import polyprofile as _prof
from .polystab import (_RHO_TOL, _U, _companion_roots, _p_and_dp, _rall, _rprod, _rsum, _take,
                       _take_cols)

__all__ = []

#: Largest degree of the top part ``T`` (its roots: closed form up to 2,
#: companion eigenvalues above).
_MAX_TOP = 8

#: Relative slack of the Rouche inequality (covers the rounding of the few
#: products and sums that form both sides, each below ``(e + 16) u``).
_SLACK = 1e-12

#: Candidate circles between ``T``'s outer roots and the rest, as fractions
#: of the way down from the outer discs' inner edge (and the optimum of
#: ``R^e prod |R - |r_i||`` below them, :func:`_rouche_radii`).
_FRACTIONS = (0.05, 0.15, 0.35, 0.6)

#: Newton steps at most of the first pass from ``T``'s root
#: (:func:`analysis.polycluster._polish`: a start stops after a step below
#: ``_STEP_STOP |z|``, and its disc comes from that step; from ``T``'s root
#: the error falls as ``d^(2^k)``, ``d`` ~ the tail's perturbation, so most
#: cells stop after two or three steps).  A row still moving after them is
#: left to the ring and cluster stages, which start it elsewhere.
_FIRST_STEPS = 11


def top_split(exps, nd, max_degree=_MAX_TOP):
    """``(i, e, dT)`` of the largest exponent gap below ``exps[i] = e`` (the
    top part ``T`` is ``exps[:i + 1]``, of degree ``dT = nd - e``), or None
    when ``dT`` is not in ``[1, max_degree]`` or ``e < 2 dT`` (not a long
    delay line)."""
    exps = np.asarray(exps)
    if exps.size < 2:
        return None
    i = int(np.argmax(exps[:-1] - exps[1:]))
    e = int(exps[i])
    dT = int(nd - e)
    if not 1 <= dT <= max_degree or e < 2 * dT:
        return None
    return i, e, dT


def ring_split(exps, nd):
    """:func:`top_split` of a delay ring ``z^e T(z) + b``: one tail
    coefficient, at ``z^0`` (None otherwise)."""
    split = top_split(exps, nd)
    if split is None or len(exps) != split[0] + 2 or int(exps[-1]) != 0:
        return None
    return split


def _top_coefficients(cv, exps, nd, i, dT):
    """The top part's coefficients ``(m, dT + 1)``, highest power first
    (zeros where ``T`` has no term), from the core columns ``cv[:, :i + 1]``."""
    if i == dT and all(int(nd - exps[col]) == col for col in range(i + 1)):
        # every power of T has a term (exps[:i + 1] = nd, nd - 1, ..., e):
        # the columns themselves, copied (the values written below), in
        # their layout (contiguous columns stay so)
        return np.array(cv[:, :i + 1], order="K")
    tc = np.zeros((cv.shape[0], dT + 1))
    for col in range(i + 1):
        tc[:, int(nd - exps[col])] = cv[:, col]
    return tc


def _top_roots(tc, dT, columns=False):
    """All roots (m, dT) of the monic top parts ``tc`` (m, dT + 1) (every
    coefficient, descending): closed form for ``dT <= 2`` (the smaller real
    root of a quadratic from the product, no cancellation), else companion
    eigenvalues.  Approximations only: :func:`_top_discs` certifies.
    ``columns``: for ``dT = 2`` each root's column contiguous (the same
    values; the first pass's column arithmetic on them runs on contiguous
    operands)."""
    m = tc.shape[0]
    with np.errstate(all="ignore"):
        if dT == 1:
            return (-tc[:, 1] + 0j)[:, None]
        if dT == 2:
            b, c = tc[:, 1], tc[:, 2]
            disc = b * b - 4.0 * c
            re = disc >= 0
            if columns:  # ov[i, k, 0 / 1]: the real / imaginary part of root k of row i
                out = np.empty((2, m), dtype=complex)
                ov = out.view(np.float64).reshape(2, m, 2).transpose(1, 0, 2)
                out = out.T
            else:
                out = np.empty((m, 2), dtype=complex)
                ov = out.view(np.float64).reshape(m, 2, 2)
            # the real and imaginary parts written in real arithmetic: the
            # real rows (q, 0), (c / q, 0); the complex ones -b / 2 + i y
            # and its conjugate, y = sqrt(-disc) / 2 (the complex expression's
            # values: its real part is -b / 2 + 0 s, its imaginary 0.5 s).
            # A block of rows all real (all complex) skips the other kind's
            # values (on such rows y = 0.5 sqrt(0) = +0, 0 - y = +0; q, c / q
            # are not read)
            kind = 1 if re.all() else (-1 if not re.any() else 0)
            if kind >= 0:
                s = np.sqrt(np.where(re, disc, 0.0)) if kind == 0 else np.sqrt(disc)
                q = -0.5 * (b + np.where(b >= 0, s, -s))
                r2 = c / q
                np.copyto(r2, 0.0, where=q == 0)  # (0 where q = 0, as c / 1 -> 0 did)
            if kind == 1:
                ov[:, 0, 0] = q
                ov[:, 1, 0] = r2
                ov[:, :, 1] = 0.0
            else:
                s = np.sqrt(np.where(re, 0.0, -disc)) if kind == 0 else np.sqrt(-disc)
                x = -0.5 * b + 0.0 * s
                y = 0.5 * s
                ov[:, 0, 0] = np.where(re, q, x) if kind == 0 else x
                ov[:, 0, 1] = y
                ov[:, 1, 0] = np.where(re, r2, x) if kind == 0 else x
                ov[:, 1, 1] = 0.0 - y
            if _prof._REC is not None:  # the closed form: 18 operations, 2 roots
                _prof.work("r", 16 * m, 16)
                _prof.work("f", 2 * m, 2)
            return out
    cols = np.arange(dT + 1)
    good = np.all(np.isfinite(tc), axis=1)
    out = np.full((m, dT), np.nan + 0j)
    if good.any():
        out[good] = _companion_roots(tc[good], cols, dT)
    return out


def _disjoint(r, d, dT):
    """Inclusion radii ``d`` (m, dT) about the roots ``r`` with non-finite
    ones set to inf, and ``ok`` (m,): every radius finite and the discs
    pairwise disjoint (so each holds exactly one root); ``dT`` roots a row."""
    fin = np.isfinite(d)
    np.copyto(d, np.inf, where=~fin)
    ok = _rall(fin)
    for i in range(dT):
        for j in range(i):
            ok &= np.abs(r[:, i] - r[:, j]) > (d[:, i] + d[:, j]) * (1.0 + 1e-12)
    if _prof._REC is not None:
        pairs = dT * (dT - 1) // 2
        _prof.work("r", d.size * 3 + 4 * pairs * d.shape[0], 3 + 4 * pairs)
        _prof.work("f", pairs * d.shape[0], pairs)
    return d, ok


def _top_values(tc, dT, r, ar):
    """``T(r)``, ``T'(r)`` and their Horner bounds ``S = sum_j |t_j|
    |r|^(dT - j)``, ``S'`` (real) at the roots ``r`` (m, dT) of the monic
    ``tc`` (m, dT + 1), ``ar = |r|``: for ``dT <= 2`` by the explicit ``T =
    (z + t_1) z + t_2``, ``T' = 2 z + t_1``, else by :func:`_p_and_dp`.
    The evaluation of :func:`_top_discs` and
    :func:`analysis.polyring._box_top_discs` (call it under
    ``np.errstate(all="ignore")``)."""
    if dT == 1:
        t1 = tc[:, 1, None]
        dp = np.ones(r.shape)
        return r + t1, dp, ar + np.abs(t1), dp
    if dT == 2:
        t1, t2 = tc[:, 1, None], tc[:, 2, None]
        a1 = np.abs(t1)
        return ((r + t1) * r + t2, 2.0 * r + t1, (ar + a1) * ar + np.abs(t2),
                2.0 * ar + a1)
    exps = np.arange(dT, -1, -1)
    p, dp = _p_and_dp(r, tc, exps)
    S, dS = _p_and_dp(ar, np.abs(tc), exps)  # real: the complex form's real part
    return p, dp, S.real, dS.real


def _top_discs(tc, dT, r, ar=None):
    """Newton inclusion radii ``delta`` (m, dT) of the roots ``r`` of the
    centre polynomials ``tc`` (exact doubles; Horner rounding ``10 (dT + 1)
    eps`` allowed for), and ``ok`` (m,): the ``dT`` discs pairwise disjoint
    (so each holds exactly one root) and finite.  ``dT <= 2`` by the
    explicit ``T = (z + t_1) z + t_2``, ``T' = 2 z + t_1`` (the same bound);
    ``ar = |r|`` when the caller has it."""
    with np.errstate(all="ignore"):
        ar = np.abs(r) if ar is None else ar
        if dT == 2 and (not np.iscomplexobj(r) or _pair_rows(r)):  # (real r: real pairs)
            return _top2_discs(tc, r, ar)
        p, dp, S, dS = _top_values(tc, dT, r, ar)
        g = 10.0 * (dT + 1) * np.finfo(float).eps
        den = np.abs(dp) - g * dS
        d = dT * (np.abs(p) + g * S) / np.where(den > 0, den, np.nan) * (1.0 + 16.0 * _U)
    if _prof._REC is not None:
        _prof.work("f", 3 * r.size, 3)
        _prof.work("r", 10 * r.size, 10)
    return _disjoint(r, d, dT)


def _pair_rows(r):
    """Whether every row of the two roots ``r`` (m, 2) is a real pair (both
    imaginary parts zero) or a conjugate pair (bitwise; nan rows count),
    as :func:`_top_roots` gives them."""
    r0, r1 = r[:, 0], r[:, 1]
    fine = (r1.imag == 0) & (r0.imag == 0)
    fine |= (r1.real == r0.real) & (r1.imag == -r0.imag)
    fine |= np.isnan(r0) | np.isnan(r1)
    return bool(fine.all())


def _top2_discs(tc, r, ar, tdev=None):
    """:func:`_top_discs` for ``dT = 2`` on rows of real or conjugate root
    pairs (:func:`_pair_rows`), bitwise its complex form: the first
    column's discs as there; the second's, on a real row, by the same
    operations in real arithmetic (a complex product or sum with zero
    imaginary parts has the real one's real part, and ``|x + 0i| = |x|``);
    on a conjugate row the first's (``p(conj r) = conj p(r)`` exactly: the
    complex product of conjugates is the conjugate of the product, operation
    by operation, and ``|conj r| = |r|``).  With ``tdev`` (the box
    half-widths of ``T``'s coefficients) the allowance of
    :func:`analysis.polyring._box_top_discs` is added, in its order."""
    t1, t2 = tc[:, 1], tc[:, 2]
    a1, a2 = np.abs(t1), np.abs(t2)
    g = 30.0 * np.finfo(float).eps  # 10 (dT + 1) eps
    r0, u = r[:, 0], r[:, 1].real
    d = np.empty_like(ar)  # (ar's layout: its columns contiguous where they are)
    # the second column only where some row is real (on conjugate rows the
    # first column's disc is taken below)
    pair = np.iscomplexobj(r) and not (r[:, 1].imag == 0).any()
    for j in ((0,) if pair else (0, 1)):
        a = ar[:, j]
        rj = r0 if j == 0 else u
        # num = |(r + t1) r + t2| + g ((a + a1) a + a2), den = |2 r + t1| - g
        # (2 a + a1), updated in place (the same operations, the same values)
        v = rj + t1
        v *= rj
        v += t2
        num = np.abs(v)
        w = a + a1
        w *= a
        w += a2
        w *= g
        num += w
        v = rj * 2.0
        v += t1
        den = np.abs(v)
        w = a * 2.0
        w += a1
        w *= g
        den -= w
        if tdev is not None:
            w = tdev[:, 0] * a
            w += tdev[:, 1]
            w *= a
            w += tdev[:, 2]
            num += w
            w = tdev[:, 0] * 2.0
            w *= a
            w += tdev[:, 1]
            den -= w
        np.copyto(den, np.nan, where=~(den > 0))
        num *= 2.0
        num /= den
        num *= 1.0 + 16.0 * _U
        d[:, j] = num
    if pair:
        d[:, 1] = d[:, 0]
    elif np.iscomplexobj(r):
        d[:, 1] = np.where(r[:, 1].imag != 0, d[:, 0], d[:, 1])
    if _prof._REC is not None:
        _prof.work("f", 3 * r.size, 3)
        _prof.work("r", (10 if tdev is None else 22) * r.size, 10 if tdev is None else 22)
    return _disjoint(r, d, 2)


def _parts(cv, exps, nd, crel, split, dev=True):
    """Top coefficients (all ``dT + 1``), their box half-widths
    (:func:`_top_dev`; None without ``dev``), and the tail's ``(|b_j| +
    dev_j)`` with its exponents."""
    i, e, dT = split
    m = cv.shape[0]
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    tc = _top_coefficients(cv, exps, nd, i, dT)
    tdev = _top_dev(tc, g) if dev else None
    tail = np.abs(cv[:, i + 1:]) * (1.0 + g)
    if _prof._REC is not None:
        _prof.work("r", m * ((3 if dev else 0) * (dT + 1) + 2 * (cv.shape[1] - i - 1)), 4)
    return tc, tdev, tail, np.asarray(exps[i + 1:], dtype=np.int64)


def _top_dev(tc, g):
    """The box half-widths ``g |t_j|`` of the top coefficients ``tc``, 0 for
    the leading 1 (monic: exact)."""
    tdev = g * np.abs(tc)
    tdev[:, 0] = 0.0
    return tdev


def _margin(R, e, ar, d, tdev, tail, texps):
    """``(ok, n_in)`` of the Rouche inequality on ``|z| = R`` (module
    docstring); ``R`` (m,), ``ar``/``d`` (m, dT) the top roots' moduli and
    discs.  The powers of ``R`` by products (their rounding, below ``(e +
    16) u``, is in :data:`_SLACK`)."""
    with np.errstate(all="ignore"):
        m, dT = ar.shape
        # column by column, updated in place: gap_j = |R - |r_j|| - delta_j,
        # lt = prod_j gap_j (analysis.polystab._rprod's order), and the
        # tests (the same operations, so the same values)
        lt = okg = n_in = None
        for j in range(dT):
            a, dj = ar[:, j], d[:, j]
            gj = R - a
            np.abs(gj, out=gj)
            gj -= dj
            if lt is None:
                lt, okg = gj, gj > 0
            else:
                lt *= gj
                okg &= gj > 0
            inside = a + dj < R
            if n_in is None:
                n_in = inside.astype(np.int64)
            else:
                n_in += inside
        dev = tdev[:, 0].copy()  # sum_j tdev_j R^(dT - j), by Horner
        for j in range(1, dT + 1):
            dev *= R
            dev += tdev[:, j]
        lt -= dev
        if np.all(texps == 0):
            bs = tail.sum(axis=1) if tail.shape[1] != 1 else tail[:, 0].copy()
        else:
            bs = _rsum(tail * R[:, None] ** texps[None, :])
        rhs = _rpow(R, e)
        rhs *= lt
        rhs *= 1.0 - _SLACK
        ok = okg
        ok &= lt > 0
        ok &= np.isfinite(bs)
        bs *= 1.0 + _SLACK
        ok &= bs < rhs
        ok &= R > 0
    if _prof._REC is not None:
        _prof.work("r", m * (7 * dT + 3 * (dT + 1) + 3 * texps.size + 12),
                   7 + 3 + 3 + 12)
        _prof.work("f", m * dT, 1)
    return ok, n_in


def _rpow(x, k):
    """``x ** k`` (integer ``k >= 0``) of a real array by squaring (the
    product starts at the first factor: ``1 * b = b`` exactly)."""
    out = None
    b = x
    while k:
        if k & 1:
            out = b if out is None else out * b
        k >>= 1
        if k:
            b = b * b
    if out is None:
        return np.ones_like(x)
    return out.copy() if out is x else out


def _rouche_top_count(cv, exps, nd, R, crel):
    """Certified zero count in ``|z| < R`` by Rouche against the top part
    (module docstring), for the box of each polynomial.  ``cv`` (m, t) the
    nonzero coefficients at descending ``exps``; returns ``(count, ok)``
    (``ok`` False where the inequality does not hold or the polynomial is
    not a long delay line)."""
    m = cv.shape[0]
    count = np.zeros(m, dtype=np.int64)
    ok = np.zeros(m, dtype=bool)
    split = top_split(exps, nd)
    if split is None or m == 0:
        return count, ok
    tc, tdev, tail, texps = _parts(cv, exps, nd, crel, split)
    r = _top_roots(tc, split[2])
    d, okd = _top_discs(tc, split[2], r)
    okm, n_in = _margin(np.asarray(R, dtype=float), split[1], np.abs(r), d, tdev, tail,
                        texps)
    ok = okd & okm
    count[ok] = split[1] + n_in[ok]
    return count, ok


def _rouche_radii(e, outer_in, lower, q):
    """Candidate radii (m, c) below the outer discs' inner edge ``outer_in``
    and above ``lower``: the maximiser ``outer_in e / (e + q)`` of ``R^e
    (rho - R)^q`` and the fractions :data:`_FRACTIONS` of the way down."""
    span = outer_in - lower
    cands = [np.maximum(outer_in * e / (e + q), lower + 0.5 * span)]
    cands += [outer_in - f * span for f in _FRACTIONS]
    return np.stack(cands, axis=1)


def _delay_line_radius(cv, exps, nd, crel, tol=_RHO_TOL, details=True):
    r"""Certified spectral radius of long delay lines whose dominant roots
    are the top part's (module docstring).

    Per cell: the roots ``r_i`` of ``T`` (with inclusion discs), sorted by
    modulus; the outer group (the largest modulus, with its conjugate) is
    polished as roots of ``p`` (:func:`analysis.polycluster._polish`, discs
    ``e``); radii ``R`` between the outer group's discs and the next root of
    ``T`` are tried (:func:`_rouche_radii`) until the inequality holds, with
    the polished discs outside ``R`` and disjoint (a complex root's disc from
    its mirror).  Returns ``(rho, z, ok, R, q)``: ``z`` the dominant root
    (``Im >= 0``), ``q`` the number of roots proved outside ``R`` (nan / 0
    where not accepted); without ``details`` ``(rho, z, ok)`` only, ``z``
    a function returning that array (the first pass of
    :func:`analysis.polynodes._radius_nodes`, whose cluster stage alone
    reads the roots: ``R`` and ``q`` are neither formed nor scattered, ``z``
    only where asked for).

    ``cv`` in any layout; the closed forms' narrow coefficients come column
    by column (:class:`analysis.polyradius._Rows`) and are taken so, with
    ``T``'s coefficients, roots and discs stored so too: the column
    arithmetic on contiguous operands, the rows gathered by
    :func:`analysis.polystab._take_cols`.  Elementwise throughout: the same
    values as on a row-major copy (``tests/test_column_layout.py``).
    """
    from .polycluster import _polish

    m = cv.shape[0]
    m0 = m
    rho = np.full(m, np.nan)
    ok = np.zeros(m, dtype=bool)
    if details:
        zt = np.full(m, np.nan + 0j)
        outs = (rho, zt, ok, np.full(m, np.nan), np.zeros(m, dtype=np.int64))
    else:  # z on demand (the caller's cluster stage only)
        outs = (rho, lambda: np.full(m0, np.nan + 0j), ok)
    split = top_split(exps, nd)
    if split is None or m == 0:
        return outs
    _, e, dT = split
    # (T's box half-widths on the rows kept below only)
    tc, _, tail, texps = _parts(cv, exps, nd, crel, split, dev=False)
    r = _top_roots(tc, dT, columns=True)
    with np.errstate(all="ignore"):
        ar = np.abs(r)
        key = np.where(np.isfinite(ar), ar, -np.inf)
        if dT == 2:  # the sort of two columns: a swap where the second is larger
            sw = key[:, 1] > key[:, 0]  # (rare: _top_roots puts the larger first)
            if sw.any():
                r, ar = _swap(sw, r), _swap(sw, ar)
        elif dT > 2:
            order = np.argsort(-key, axis=1)
            r = np.take_along_axis(r, order, axis=1)
            ar = np.take_along_axis(ar, order, axis=1)
        # the rows no Rouche radius below T's outer root can certify
        # (_hopeless) take no disc and no Newton step: their result is the
        # refusal anyway; the rows whose roots of T are all real come first
        # (nr of them): their discs and Newton iterates are real, so they are
        # computed in real arithmetic (the same values: a complex product or
        # sum with zero imaginary parts has the real one's real part, and
        # |x + 0i| = |x|), at a fraction of a complex operation's cost
        hope = ~_hopeless(ar[:, 0], tail, texps, e, nd)
        real = _rall(r.imag == 0)
        keep = np.concatenate((np.flatnonzero(hope & real), np.flatnonzero(hope & ~real)))
        nr = int(np.count_nonzero(hope & real))
        if keep.size < m or nr not in (0, m):
            # the rows kept: their coefficients and T's roots gathered, what
            # is elementwise in them formed again (the same values: T's
            # coefficients copied, the tail's bound, |r|), at a fraction of
            # a gather's cost
            cv, r = _take_cols(cv, keep), _take_cols(r, keep)
            tc, _, tail, _ = _parts(cv, exps, nd, crel, split, dev=False)
            ar = np.abs(r)
            m = keep.size
    tdev = _top_dev(tc, 10.0 * (nd + 1) * np.finfo(float).eps + crel)
    # (the real rows' roots as a real array, each column contiguous)
    d, okd = _top_discs(tc[:nr], dT, np.asfortranarray(r[:nr].real), ar[:nr])
    if nr < m:
        dc, okc = _top_discs(tc[nr:], dT, r[nr:], ar[nr:])
        d, okd = (dc, okc) if nr == 0 else (np.concatenate((d, dc)), np.concatenate((okd, okc)))
    with np.errstate(all="ignore"):
        # outer group: the largest root and, if complex, its conjugate
        cplx = np.abs(r[:, 0].imag) > d[:, 0]
        q = np.where(cplx, 2, 1)
        if dT == 1:
            nxt = np.zeros(m)
        else:  # the next root of T below the outer group, with its disc
            nxt_i = np.minimum(q, dT - 1)[:, None]
            nxt = (ar[:, 1] + d[:, 1] if dT == 2 else
                   (np.take_along_axis(ar, nxt_i, 1) + np.take_along_axis(d, nxt_i, 1))[:, 0])
            nxt = np.where(q < dT, nxt, 0.0)
        # Newton from T's root to convergence (_polish, with its discs): the
        # real rows in real arithmetic (their iterates stay real), the others
        # from the start folded to Im >= 0
        z = np.empty(m, dtype=complex)
        ez = np.empty(m)
        for rows, z1 in ((slice(0, nr), r[:nr, 0].real),
                         (slice(nr, m), np.where(r[nr:, 0].imag < 0, r[nr:, 0].conj(),
                                                 r[nr:, 0]))):
            if not z1.size:
                continue
            zs, es = _polish(cv[rows], exps, nd, crel, z1[:, None].copy(),
                             steps=_FIRST_STEPS, lost=False)
            z[rows], ez[rows] = zs[:, 0], es[:, 0]
        az = np.abs(z)
        inner = np.minimum(az - ez, ar[:, 0] - d[:, 0])
        lower = np.maximum(nxt, 0.0)
        good = okd & np.isfinite(ez) & (inner > lower) & (2.0 * ez <= tol * np.maximum(1.0, az))
        if _prof._REC is not None:
            _prof.work("r", 16 * m, 16)
            _prof.work("f", m, 1)
        # a complex dominant root: its disc disjoint from the mirror disc
        good &= np.where(cplx, z.imag > ez * (1.0 + 1e-12), np.abs(z.imag) <= ez)
        if not good.any():
            return outs
        # the candidate radii of every row (nan where not good, so that every
        # test below fails there): the first candidate on every row without
        # gathers, then the others at once on the rows left (per row the
        # first that holds, as one by one)
        # (_rouche_radii's first column on every row, its others on the rows
        # left: the same values, elementwise)
        oi = np.where(good, inner, np.nan)
        R0 = np.maximum(oi * e / (e + q), lower + 0.5 * (oi - lower))
        done, n_in = _margin(R0, e, ar, d, tdev, tail, texps)
        # exactly q roots outside: the outer group's, in the polished discs
        done &= (n_in == dT - q) & (R0 < inner) & (R0 > lower)
        Rbest = np.where(done, R0, np.nan) if details else None
        todo = np.flatnonzero(good & ~done)
        if todo.size:
            Rc = _rouche_radii(e, oi[todo], lower[todo], q[todo])
            nc = Rc.shape[1] - 1
            Rt = Rc[:, 1:].T.ravel()  # candidate-major
            ii = np.tile(todo, nc)
            okm, n_in = _margin(Rt, e, _take_cols(ar, ii), _take_cols(d, ii), _take_cols(tdev, ii),
                                _take(tail, ii), texps)
            okm &= (n_in == dT - q[ii]) & (Rt < inner[ii]) & (Rt > lower[ii])
            okm = okm.reshape(nc, todo.size)
            hit = okm.any(axis=0)
            th = todo[hit]
            done[th] = True
            if details:
                Rbest[th] = Rc.ravel()[np.flatnonzero(hit) * Rc.shape[1] + 1
                                       + np.argmax(okm, axis=0)[hit]]
    # the rows' results at their places (keep): nan, False, 0 where not done
    # (keep is 0..m-1 when no row was dropped or moved: the arrays as they are)
    same = keep.size == rho.size and nr in (0, keep.size)

    def zvals():
        zk = np.where(done, np.where(cplx, z, z.real + 0j), np.nan + 0j)
        if same:
            return zk
        zt = np.full(m0, np.nan + 0j)
        zt[keep] = zk
        return zt

    rk = np.where(done, az, np.nan)
    if not details:
        if same:
            return rk, zvals, done
        rho[keep] = rk
        ok[keep] = done
        return rho, zvals, ok
    vals = (rk, zvals(), done, Rbest, np.where(done, q, 0))
    if same:
        return vals
    for out, v in zip(outs[:1] + outs[2:], vals[:1] + vals[2:]):
        out[keep] = v
    return (rho, vals[1]) + outs[2:]


def _swap(sw, x):
    """The two columns of ``x`` (m, 2) exchanged on the rows ``sw``."""
    out = np.empty_like(x)
    out[:, 0] = np.where(sw, x[:, 1], x[:, 0])
    out[:, 1] = np.where(sw, x[:, 0], x[:, 1])
    return out


def _hopeless(ar0, tail, texps, e, nd):
    r"""Rows whose Rouche inequality of :func:`_delay_line_radius` holds on
    no circle below ``T``'s outer root ``|r_0| = ar0``: with ``R <
    |r_0|`` every factor ``||r_i| - R| - delta_i`` is at most ``|r_0|`` and
    the outer one at most ``|r_0| - R``, so the right side is at most
    ``R^e (|r_0| - R) |r_0|^{dT - 1}``, and each tail term ``t_k R^{e_k}``
    of the left side must be below it: ``t_k < R^{e - e_k} (|r_0| - R)
    |r_0|^{dT - 1} <= kappa(e - e_k) |r_0|^{nd - e_k}``, ``kappa(n) = (n /
    (n + 1))^n / (n + 1)`` (the maximum of ``t^n (1 - t)``).  Hopeless
    where some term exceeds twice that (rounding room: the inequality's own
    products and :func:`_rpow`'s, each below ``(nd + 16) u`` relative); nan
    compares False (not hopeless)."""
    out = np.zeros(ar0.shape, dtype=bool)
    with np.errstate(all="ignore"):
        for k, ek in enumerate(texps):
            n = e - int(ek)
            kap = (n / (n + 1.0)) ** n / (n + 1.0)
            out |= tail[:, k] > 2.0 * kap * _rpow(ar0, nd - int(ek))
    return out


#: Names of the crossings count and the ring starts (analysis.polyring),
#: importable from here.
_RING_NAMES = frozenset((
    "_box_top_discs", "_RING_K", "_RING_SPLIT", "_RING_SPLIT_FIRST", "_RING_CHUNK",
    "_LOCATE_STEPS", "_ARC_TURN", "_ring_count", "_ring_eval", "_arc_lipschitz",
    "_arc_slack", "_arc_bounds", "_arc_crossings", "_arc_counts", "_ring_level1",
    "_ring_arcs", "_split_arcs", "_RING_DIRS", "ring_starts",
))


def __getattr__(name):
    if name in _RING_NAMES:  # loaded on first use (it imports this module)
        from . import polyring

        return getattr(polyring, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
