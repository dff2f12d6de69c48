r"""The one-parameter table route of the certified spectral radius.

For a group of monic polynomials whose coefficients are an affine family
``c(b) = c0 + b r`` of one parameter ``b`` (fitted and checked cell by cell,
:func:`_one_parameter_family`): a warm-start table over the range of ``b``
(:func:`_dominant_table`: node roots by companion eigenvalues and Aberth's
iteration, interval certificates of the number of roots outside a
separating circle, by Schur-Cohn up to core degree ``_DOM_MAX_DEGREE`` and
by the argument principle above it), then per cell Newton on the dominant
root only from the table, accepted by its inclusion disc and the interval's
certificate (:func:`_dominant_chunk`); above core degree ``_DOM_MAX_DEGREE``
a base interval where the dominant pair turns from real to complex takes a
certificate of the two roots outside a circle below the pair instead of
refinement, and its cells Newton on both roots of the pair
(:func:`_pair_table`, :func:`_pair_cells`); a second chance for the cells
left (:func:`_dominant_rescue`: more Newton steps, a certificate of the
cell's own).  The dispatcher is
:func:`analysis.polyradius._radius_of_coefficients`.

The Schur-Cohn and circle-count kernels are called as
:mod:`analysis.polyradius` names them (``_pr._schur_cohn_count``, ...), so
that one replacement there (the tests' refused certificates) reaches every
route.

References: M. Marden, Geometry of Polynomials, 2nd ed., 1966 (Schur-Cohn);
P. Henrici, Applied and Computational Complex Analysis I, 1974 (argument
principle, inclusion discs); O. Aberth, Math. Comp. 27 (1973) 339-344.
"""

from __future__ import annotations

import math

import numpy as np

from . import polyprofile as _prof
from .polystab import (
    _NEWTON_MAX_ITER,
    _p_and_dp,
    _RHO_TOL,
    _U,
    _companion_roots,
    _disc_bound,
    _dominant_of_roots,
    _sparse_horner,
    _step_disc,
)

__all__ = []


class _Facade:
    """:mod:`analysis.polyradius`'s names, looked up at call time (it imports
    this module, so not at import time)."""

    def __getattr__(self, name):
        from . import polyradius

        return getattr(polyradius, name)


_pr = _Facade()

#: Largest core degree of the Schur-Cohn root counts; above it their rounding
#: bound grows too fast to certify (measured: the 47-state human delay line
#: certifies no interval) and the counts come from the argument principle
#: on the circle (:func:`analysis.polystab._circle_count`).
_DOM_MAX_DEGREE = 16

#: Samples on the circle of the argument-principle certificates (at least
#: ``4 (nd + 1)``, a power of 2; 8 times as many where they fail).
_WINDING_K = 256

#: Base intervals of the warm-start table (uniform in asinh(b / b_scale)).
_TABLE_BASE = 64

#: Base nodes of the table with companion roots (every ``_STRIDES[0]``-th),
#: then by Aberth's iteration from the nearest nodes' roots (every
#: ``_STRIDES[1]``-th, ..., then the others and the refinement nodes,
#: :func:`_family_roots`).  Companion roots of the 47-state loop cost ~0.3
#: ms a node, Aberth's 3-5 iterations ~0.03 ms a node plus ~0.1 ms an
#: iteration; (32, 8, 1) was slower on the README path/human table (4 of 6
#: nodes 8 apart did not converge: 13.3-17 against 10.6-11.7 ms).
_STRIDES = (8, 1)

#: Refinement levels of a base interval whose certificate fails somewhere:
#: it is split into 2**level sub-intervals, level by level in this sequence.
_TABLE_LEVELS = (0, 2, 5)

#: Most refined base intervals whose remaining refinement levels are done in
#: one round (:func:`_refine_at_once`) at degree >= ``_ABERTH_MIN_DEGREE``.
_AT_ONCE_ROWS = 2

#: Cells per chunk of the dominant-root route (the working set of one chunk,
#: ~20 complex arrays, stays in cache).
_DOM_CHUNK = 8192

#: Newton steps every cell takes before the first check; cells not yet
#: certified take up to ``_NEWTON_MAX_ITER`` in all.
_DOM_NEWTON = 2

#: The same above core degree ``_DOM_MAX_DEGREE``: the inclusion radius
#: ``nd |p/p'|`` asks for a smaller Newton step (measured on the 47-state
#: path/human map from the table's linear warm start: after 2 steps 85% of
#: the cells were not yet accepted, after 4 under 1%).  The nodes route
#: (:mod:`analysis.polynodes`) starts from its nodes' roots.
_DOM_NEWTON_HIGH = 4

#: The table route's steps above core degree ``_DOM_MAX_DEGREE``, from its
#: cubic warm start (:func:`_hermite_terms`; the same map: after 2 steps 2.1%
#: not yet accepted, after 3 0.5%), then up to ``_DOM_NEWTON_HIGH`` in all
#: where the next step is above ``_STEP_MORE`` (:func:`_dominant_chunk`: 2
#: steps and 2 200 extra cell-steps cost 9.1-9.6 ms on the map's 5 chunks
#: against 10.3-10.7 for 3 steps and 356, load 5; the same 39 908 cells
#: accepted, 8 080 radii move by <= 8.9e-16).
_DOM_NEWTON_TABLE_HIGH = 2


def _first_steps(nd, table=False):
    if nd <= _DOM_MAX_DEGREE:
        return _DOM_NEWTON
    return _DOM_NEWTON_TABLE_HIGH if table else _DOM_NEWTON_HIGH


def _hermite(nd):
    """True where the table's warm start is cubic (:func:`_hermite_terms`):
    above core degree ``_DOM_MAX_DEGREE``.  Below it (the perfect users'
    loops, degree 2-3: two Newton steps of a few operations) its extra
    operations cost more than they save (README rcm/perfect map, load 4:
    3.97-3.99 against 4.36-4.40 ms; with one step instead of two 4.9-5.1
    ms), although the radii it gives are closer to the roots (of 200 changed
    cells, 40-digit roots: within 4e-15 against 2.5e-10 from the linear
    start's two steps, inside the 1e-9 tolerance either way)."""
    return nd > _DOM_MAX_DEGREE

#: Candidate separating radii, as fractions of the way from the largest
#: non-dominant root modulus to the dominant one (see _certify_intervals).
_SEP_FRACTIONS = (0.5, 0.3, 0.7, 0.15, 0.85, 0.4, 0.6)

#: Relative slack of a certified box in ``b`` beyond its interval.
_BOX_SLACK = 1e-12

#: Most boxes (intervals times candidate radii) for which
#: :func:`_certify_intervals` tries every candidate radius in one Schur-Cohn
#: call instead of the first, then the others where it fails (core degree
#: <= ``_DOM_MAX_DEGREE``: a table of ~100 nodes spends its time in numpy's
#: per-call cost, ~1 us a call, not in the arithmetic).
_SEP_BATCH = 4096


def _certify_intervals(bl, bh, dl, dh, fam):
    """Certificates of ``b``-intervals of a one-parameter family.

    Interval ``[bl, bh]`` (arrays), with the dominant data ``(z, k, rho1,
    rho2)`` of :func:`_dominant_of_roots` at both ends (``dl``, ``dh``).  A
    separating radius ``R`` between ``hi = max rho2`` and ``lo = min rho1``
    of the ends is certified (:func:`analysis.polystab._schur_cohn_count` on ``p_b(R w)`` over
    the box of ``b`` in the interval widened by ``_BOX_SLACK``) when every
    polynomial of the family on the interval has exactly ``nd - k`` zeros
    in ``|z| < R`` and none on the circle.  The recursion has nonessential
    singularities (some ``delta_j = 0`` with no zero on the circle, e.g.
    ``delta_1 = a_0^2 - a_n^2 = 0`` when ``|p(0)| = R^n`` for a monic
    ``p``); they lie on curves in the ``(R, b)`` plane, so the radii
    ``hi + f (lo - hi)``, ``f`` in ``_SEP_FRACTIONS``, are all tried and the
    first that holds over the whole interval is kept.  Returns ``(good, k, R,
    lo_b, hi_b, rho2)``: ``[lo_b, hi_b]`` the ``b`` range a cell must lie in to
    use it, ``rho2`` the larger next radius of the ends.
    """
    kl, kh = dl[1], dh[1]
    lo1 = np.minimum(dl[2], dh[2])
    hi2 = np.maximum(dl[3], dh[3])
    sep = (kl == kh) & (lo1 > hi2 * (1.0 + 1e-9)) & (lo1 > 0)
    eta = _BOX_SLACK * np.maximum(np.abs(bl), np.abs(bh)) + 1e-300
    bm = 0.5 * (bl + bh)
    hw = (0.5 * (bh - bl) + eta) * (1.0 + 4.0 * _U) + _U * np.abs(bm)
    # the first candidate radius on every interval, then the others in one
    # batch where it fails; the first that holds (each row's count is its own)
    todo = np.flatnonzero(sep)
    fr = np.asarray(_SEP_FRACTIONS)
    Rc = hi2[todo, None] + fr[None, :] * (lo1 - hi2)[todo, None]  # (t, c)
    nc = fr.size
    ok = np.zeros((todo.size, nc), dtype=bool)
    if fam["nd"] <= _DOM_MAX_DEGREE and todo.size * nc <= _SEP_BATCH:
        # Schur-Cohn on a few hundred boxes: numpy's per-call cost, not the
        # arithmetic, is the price; every candidate in one call (each box's
        # count is its own: the same booleans as candidate by candidate)
        ok[:] = _box_count_ok(np.repeat(bm[todo], nc), np.repeat(hw[todo], nc),
                              Rc.ravel(), np.repeat(kl[todo], nc),
                              fam).reshape(todo.size, nc)
        rest = np.zeros(0, dtype=np.int64)
    else:
        ok[:, 0] = _box_count_ok(bm[todo], hw[todo], Rc[:, 0], kl[todo], fam)
        rest = np.flatnonzero(~ok[:, 0])
    if rest.size and nc > 1:
        tr = todo[rest]
        ok[rest, 1:] = _box_count_ok(
            np.repeat(bm[tr], nc - 1), np.repeat(hw[tr], nc - 1), Rc[rest, 1:].ravel(),
            np.repeat(kl[tr], nc - 1), fam).reshape(rest.size, nc - 1)
    first = np.argmax(ok, axis=1)
    good = np.zeros(bl.size, dtype=bool)
    good[todo] = ok.any(axis=1)
    Rs = np.ones(bl.size)
    Rs[todo] = Rc[np.arange(todo.size), first]
    return good, kl, Rs, bl - 0.5 * eta, bh + 0.5 * eta, hi2


def _box_count_ok(bm, hw, R, k, fam):
    """True where ``p_b(R w)``, ``|b - bm| <= hw``, has ``nd - k`` zeros inside.

    Schur-Cohn (:func:`analysis.polystab._schur_cohn_count`) up to degree ``_DOM_MAX_DEGREE``;
    above it, where that recursion's rounding bound grows too fast, the
    argument principle on the circle (:func:`_winding_box_ok`).
    """
    c0, r, exps, allow, nd = fam["c0"], fam["r"], fam["exps"], fam["allow"], fam["nd"]
    if nd > _DOM_MAX_DEGREE:
        return _winding_box_ok(bm, hw, R, k, fam)
    m = bm.size
    X0 = np.zeros((nd + 1, m))
    X1 = np.zeros((nd + 1, m))
    Rad = np.zeros((nd + 1, m))
    # every column at once (rows of (t, m) arrays; a few hundred boxes: numpy's
    # per-call cost is the price), the same operations per element as column
    # by column; the powers column by column (R ** e with a Python int e
    # takes numpy's scalar-power paths)
    pw = np.empty((exps.size, m))
    for j, e in enumerate(exps):
        pw[j] = R ** int(e)
    c0c, rc, ac = c0[:, None], r[:, None], allow[:, None]
    bmr = bm[None, :] * rc
    dev = hw[None, :] * rc
    x0 = (c0c + bmr) * pw
    x1 = dev * pw
    rad = (ac + (4.0 * _U + fam.get("crel", 0.0))
           * (np.abs(c0c) + np.abs(bmr) + np.abs(dev))) * pw
    ee = ((exps + 4) * _U)[:, None]
    X0[exps], X1[exps] = x0, x1
    Rad[exps] = (rad + ee * (np.abs(x0) + np.abs(x1))) * (1.0 + 8.0 * _U)
    count, ok = _pr._schur_cohn_count(X0, X1, Rad, nd)
    return ok & (count == nd - k)


def _winding_box_ok(bm, hw, R, k, fam):
    """:func:`_box_count_ok` by :func:`analysis.polystab._circle_count` (any degree).

    The box of ``p_b(R w)``: centre ``c0 + bm r``, half-widths ``hw |r|``
    plus the family's fit allowance and the rounding allowance ``gamma =
    10 (nd + 1) eps`` of every coefficient (as :func:`_disc_bound`).  Tried
    with ``_WINDING_K`` samples, then 8 times as many where that fails.
    """
    c0, r, exps, allow, nd = fam["c0"], fam["r"], fam["exps"], fam["allow"], fam["nd"]
    m = bm.size
    a = np.zeros((m, nd + 1))
    dev = np.zeros((m, nd + 1))
    g = 10.0 * (nd + 1) * np.finfo(float).eps + fam.get("crel", 0.0)
    with np.errstate(all="ignore"):
        # every coefficient column at once (numpy's per-call cost, not the
        # arithmetic, is the price on a few boxes); the powers column by
        # column (R ** e with a Python int e: numpy's scalar-power paths),
        # the other operations per element as column by column
        pw = np.empty((m, exps.size))
        for j, e in enumerate(exps):
            pw[:, j] = R ** int(e)
        bmr = bm[:, None] * r[None, :]
        A = (c0[None, :] + bmr) * pw
        wid = hw[:, None] * np.abs(r)[None, :]
        a[:, exps] = A
        dev[:, exps] = ((wid + allow[None, :] + g * (np.abs(c0)[None, :] + np.abs(bmr) + wid))
                        * pw * (1.0 + 8.0 * _U) + ((exps + 4) * _U)[None, :] * np.abs(A))
    return _winding_ok(a, dev, nd - k)


def _winding_ok(a, dev, want):
    """``_circle_count(a, dev) == want``, with more samples where unproved."""
    nd = a.shape[1] - 1
    K = max(_WINDING_K, 1 << int(math.ceil(math.log2(4 * (nd + 1)))))
    count, ok = _pr._circle_count(a, dev, K)
    good = ok & (count == want)
    retry = np.flatnonzero(~ok)
    if retry.size:
        c2, ok2 = _pr._circle_count(a[retry], dev[retry], 8 * K)
        good[retry] = ok2 & (c2 == np.asarray(want)[retry] if np.ndim(want) else c2 == want)
    return good


def _family_roots(fam, b, start=None, other=None):
    """Roots of the family's core polynomial at parameters ``b``.

    Companion eigenvalues (:func:`_scaled_roots`), or (``start``: the roots
    at the nearest known parameter) :func:`_aberth` from them; the rows that
    do not converge take :func:`_aberth` from ``other`` (the roots at the
    nearest known parameter on the other side, rows of NaN where there is
    none: a real dominant pair that turns complex between the two, which
    Aberth's iteration from the conjugate pair does not reach, its iterates
    staying conjugate), then companion eigenvalues.  Warm starts and
    separating radii of the table only; nothing is concluded from them (the
    certificates are the counts).

    Measured on the README path/human table (degree 47): the other side
    decides 9 of the 10 rows that did not converge, ~0.7 ms a call against
    ~0.3 ms a row of companion eigenvalues; starting both sides at once where
    the neighbours' dominant roots differ in kind cost more (twice the rows
    of a refined interval: 5.1 against 2.4 ms)."""
    cvals = fam["c0"][None, :] + b[:, None] * fam["r"][None, :]
    if start is None or fam["nd"] < _ABERTH_MIN_DEGREE:
        return _scaled_roots(cvals, fam["cols"], fam["nd"])
    z, conv = _aberth(cvals, fam["exps"], start)
    bad = np.flatnonzero(~conv)
    if bad.size and other is not None:
        has = np.isfinite(other[bad, 0])
        retry = bad[has]
        if retry.size:
            z2, conv2 = _aberth(cvals[retry], fam["exps"], other[retry])
            z[retry[conv2]] = z2[conv2]
            bad = np.concatenate([bad[~has], retry[~conv2]])
    if bad.size:
        z[bad] = _scaled_roots(cvals[bad], fam["cols"], fam["nd"])
    return z


def _two_sides(uf, ku):
    """Per point of ``uf``: the index of the nearest of ``ku`` and of the
    nearest on its other side (-1 where there is none)."""
    d = uf[:, None] - ku[None, :]
    near = np.abs(d).argmin(axis=1)
    left = d[np.arange(uf.size), near] > 0  # the nearest lies to the left
    other = np.where(left[:, None], np.where(d < 0, -d, np.inf),
                     np.where(d > 0, d, np.inf))
    far = other.argmin(axis=1)
    far[~np.isfinite(other[np.arange(uf.size), far])] = -1
    return near, far


def _roots_from_known(fam, uf, bf, ku, kz):
    """:func:`_family_roots` at ``(uf, bf)`` from the known nodes ``ku``
    (roots ``kz``): the nearest, then the nearest on the other side."""
    near, far = _two_sides(uf, ku)
    other = kz[np.maximum(far, 0)]
    other[far < 0] = np.nan
    return _family_roots(fam, bf, kz[near], other)


def _scaled_roots(cvals, cols, nd):
    """:func:`_companion_roots` of ``p(s w) / s**nd``, times ``s``.

    ``s = 2**k`` (an exact scaling) with ``k`` the rounded ``log2`` of the
    geometric mean of the nonzero roots' moduli (``|c_last|**(1 / (nd -
    e_last))``, ``e_last`` the lowest exponent).  The long human delay lines
    have coefficients from 1 down to 1e-30 (``s`` about 0.23): their companion
    matrices, unscaled, gave the dominant root's modulus to 5e-5 and the
    inner roots to 0.05 (against 50-digit mpmath ``polyroots``); scaled,
    every root to 2e-15, in 0.65 of the time (LAPACK's balancing converges
    at once).  Rows whose scaled coefficients are not finite keep ``s = 1``;
    below degree ``_ABERTH_MIN_DEGREE`` (the perfect users' loops, degree
    2-11, coefficients of one scale) the companion matrices are not scaled.
    """
    exps = nd - cols
    span = nd - int(exps[-1])
    if span <= 0 or nd < _ABERTH_MIN_DEGREE:  # small matrices: LAPACK's balancing
        return _companion_roots(cvals, cols, nd)
    with np.errstate(all="ignore"):
        k = np.rint(np.log2(np.abs(cvals[:, -1])) * (1.0 / span))
        k[~np.isfinite(k)] = 0.0
        s = np.exp2(k)
        sc = cvals * s[:, None] ** (exps[None, :] - nd).astype(float)
        bad = ~np.all(np.isfinite(sc), axis=1)
    if bad.any():
        s[bad] = 1.0
        sc[bad] = cvals[bad]
    return _companion_roots(sc, cols, nd) * s[:, None]


#: Iterations of :func:`_aberth`, and its convergence test (relative step).
#: The README path/human table's nodes converge in 3-5 (91 of 101); the
#: others do not in 8 either (a conjugate start of a real pair) and take the
#: other side's start or companion roots.
_ABERTH_ITER = 6
_ABERTH_TOL = 1e-13
_ABERTH_TOP = 3

#: Smallest degree that takes Aberth's iteration (below it the companion
#: eigenvalues of the small matrices are cheaper).
_ABERTH_MIN_DEGREE = 12


def _reciprocal_sums(z):
    r"""``s_i = sum_{j != i} 1 / (z_i - z_j)`` of every row of ``z`` (m, n).

    In real arithmetic: with ``G_ij = 1 / |z_i - z_j|^2`` (``G_ii = 0``),
    ``s_i = conj(z_i) sum_j G_ij - sum_j G_ij conj(z_j)``, the sums one
    batched real product ``G [Re z, Im z, 1]`` (numpy's complex reciprocal
    of the ``n^2`` differences is not vectorized: about 2.2 times the cost
    at ``n = 47``).  The differences are formed directly, so ``G`` is
    accurate; the two sums cancel by about ``|z_i| / min_j |z_i - z_j|``, a
    relative error of ``s`` far below what Aberth's step needs (it only
    sets the speed of convergence, not its limit: ``p(z) = 0``)."""
    m, n = z.shape
    zr = np.ascontiguousarray(z.real)
    zi = np.ascontiguousarray(z.imag)
    g = zr[:, :, None] - zr[:, None, :]
    di = zi[:, :, None] - zi[:, None, :]
    g *= g
    di *= di
    g += di
    g.reshape(m, n * n)[:, ::n + 1] = np.inf  # the diagonal: G_ii = 0
    np.divide(1.0, g, out=g)
    v = np.empty((m, n, 3))
    v[..., 0], v[..., 1], v[..., 2] = zr, zi, 1.0
    gv = np.matmul(g, v)
    g1 = gv[..., 2]
    out = np.empty((m, n), dtype=complex)
    out.real = zr * g1 - gv[..., 0]
    out.imag = gv[..., 1] - zi * g1
    return out


def _aberth(cvals, exps, z):
    """Aberth-Ehrlich iteration on all roots of monic sparse polynomials
    (``cvals`` (m, t) at descending ``exps``) from the starts ``z`` (m, nd);
    returns ``(z, converged)``: converged rows took a last step below
    ``_ABERTH_TOL`` times the root's modulus for the ``_ABERTH_TOP``
    outermost roots (the others finite)."""
    z = np.array(z, dtype=complex)
    m, nd = z.shape
    conv = np.zeros(m, dtype=bool)
    live = np.arange(m)
    with np.errstate(all="ignore"):
        for _ in range(_ABERTH_ITER):
            zl = z[live]
            p, dp = _p_and_dp(zl, cvals[live], exps)
            w = p / dp
            corr = w / (1.0 - w * _reciprocal_sums(zl))
            z[live] = zl - corr
            # the outer roots (the table's dominant data) to _ABERTH_TOL of
            # their own modulus (clusters of small roots of these delay lines
            # wander at the rounding level of their tiny coefficients)
            az = np.abs(zl)
            top = az >= np.sort(az, axis=1)[:, -min(_ABERTH_TOP, nd), None]
            ac = np.maximum(np.abs(corr), np.abs(w))  # the Newton step too
            # and no other root may reach the outer ones with its step (its
            # Newton step: an inner start of an outer root moves by about
            # its distance to it)
            thr = np.where(top, az, np.inf).min(axis=1, keepdims=True)
            done = (np.all(np.where(top, ac <= _ABERTH_TOL * az,
                                    az + ac < thr * (1.0 - 1e-9)), axis=1)
                    & np.all(np.isfinite(z[live]), axis=1))
            conv[live[done]] = True
            live = live[~done]
            if not live.size:
                break
    return z, conv


def _dominant_table(fam):
    """Warm-start table and interval certificates of a one-parameter family.

    Nodes are uniform in ``u = asinh(b / b_scale)`` over the family's range
    of ``b`` (``_TABLE_BASE`` base intervals); a base interval whose
    certificate fails anywhere is split into ``2**level`` sub-intervals (new
    nodes only), ``level`` in ``_TABLE_LEVELS`` (the remaining levels in
    one round, :func:`_refine_at_once`, below degree ``_ABERTH_MIN_DEGREE``
    or for at most ``_AT_ONCE_ROWS`` base intervals).  The nodes' roots
    (:func:`_family_roots`: companion eigenvalues, or Aberth's iteration from
    known nodes) give the dominant root for the warm start and the
    separating radii; the certificates come from :func:`_certify_intervals`.
    Above core degree ``_DOM_MAX_DEGREE`` a base interval that fails is
    first given the pair certificate (:func:`_pair_table`: two roots outside
    a circle below the top two); where that holds it is not refined (the
    README path/human table: its one failing base interval, where the pair
    turns complex, took 31 refinement nodes, 36 certificates and left 92
    cells to the rescue and 1 to eigenvalues; with the pair certificate 0
    nodes, 1 certificate, 517 cells by :func:`_pair_cells`, none left; table
    12.4 -> 9.7 ms, the map 29.4-30.5 -> 22.7 ms, one profile each, load
    ~2.5).  The result's ``pgood`` (None when no interval has the pair
    certificate) and the pair's warm-start terms are per sub-interval.
    """
    bs, blo, bhi = fam["b_scale"], fam["b_lo"], fam["b_hi"]
    pair = None
    u_lo, u_hi = math.asinh(blo / bs), math.asinh(bhi / bs)
    nb = _TABLE_BASE if u_hi > u_lo else 1
    h = (u_hi - u_lo) / nb if u_hi > u_lo else 1.0

    known_u, known_z = [], []  # every node's parameter and roots: starts for the next

    def nodes(un):
        bn = bs * np.sinh(un)
        bn[un <= u_lo] = blo
        bn[un >= u_hi] = bhi
        uf, bf = un.ravel(), bn.ravel()
        if nb == 1:  # one parameter value (e.g. a single cell): its roots once
            roots = np.repeat(_family_roots(fam, bf[:1]), bf.size, axis=0)
        elif fam["nd"] < _ABERTH_MIN_DEGREE:  # companion roots at every node
            roots = _family_roots(fam, bf)
        elif not known_u:
            # companion roots every _STRIDES[0]-th node; Aberth at every
            # later stride's nodes from the ones known by then
            roots = np.empty((uf.size, fam["nd"]), dtype=complex)
            done = np.zeros(uf.size, dtype=bool)
            for i, st in enumerate(_STRIDES):
                now = np.zeros(uf.size, dtype=bool)
                now[::st] = True
                now[-1] = True
                now &= ~done
                ix = np.flatnonzero(now)
                if not ix.size:
                    continue
                if i == 0:
                    roots[ix] = _family_roots(fam, bf[ix])
                else:
                    kn = np.flatnonzero(done)
                    roots[ix] = _roots_from_known(fam, uf[ix], bf[ix], uf[kn], roots[kn])
                done |= now
        else:
            roots = _roots_from_known(fam, uf, bf, np.concatenate(known_u),
                                      np.concatenate(known_z))
        known_u.append(uf)
        known_z.append(roots)
        dom = _dominant_of_roots(roots)
        if _hermite(fam["nd"]):
            dom = (*dom, _dominant_slope(fam, dom[0], uf, bf),
                   *_pair_of_roots(fam, roots, uf, bf))
        return bn, [a.reshape(bn.shape) for a in dom]

    un = u_lo + h * np.arange(nb + 1)
    bn, dom = nodes(un)
    # per base interval (rows): node values, (rows, 2**level + 1)
    nb_arr = np.stack([bn[:-1], bn[1:]], axis=1)
    nd_arr = [np.stack([a[:-1], a[1:]], axis=1) for a in dom]
    levels = np.zeros(nb, dtype=np.int64)
    rounds = []  # (rows, q, fields) of every refinement round
    todo = np.arange(nb)
    for step, level in enumerate(_TABLE_LEVELS):
        q = 2 ** level
        good, k, Rs, clo, chi, r2 = _certify_intervals(
            nb_arr[:, :-1].ravel(), nb_arr[:, 1:].ravel(),
            [a[:, :-1].ravel() for a in nd_arr], [a[:, 1:].ravel() for a in nd_arr], fam)
        zl, zh = nd_arr[0][:, :-1].ravel(), nd_arr[0][:, 1:].ravel()
        if _hermite(fam["nd"]):
            ha, hc = _hermite_terms(good, zl, zh, nd_arr[4][:, :-1].ravel(),
                                    nd_arr[4][:, 1:].ravel(), h / q)
        else:
            ha = hc = np.zeros(zl.size, dtype=complex)
        rounds.append((todo, q, (good, k, Rs, clo, chi, zl, zh - zl, r2, ha, hc)))
        bad = ~good.reshape(todo.size, q).all(axis=1)
        if step == 0 and _hermite(fam["nd"]) and bad.any() and nb > 1:
            # a base interval the k-certificate leaves (a dominant pair that
            # turns from real to complex inside it): the pair certificate
            # (two roots outside R); certified, it is not refined
            pair = _pair_table(nb_arr, nd_arr, np.flatnonzero(bad), dict(fam, _h=h))
            bad[pair["rows"][pair["good"]]] = False
        if step == len(_TABLE_LEVELS) - 1 or not bad.any():
            break
        if fam["nd"] < _ABERTH_MIN_DEGREE or bad.sum() <= _AT_ONCE_ROWS:
            # companion roots (no warm start from the nodes known so far), or
            # a few rows (a dominant pair that turns complex inside a base
            # interval fails at every level on the sub-interval that holds
            # the change: each round's calls, ~2 ms at degree 47, cost more
            # than the finest level's nodes of these rows): the
            # remaining levels' nodes and certificates in one round, then
            # the same selection level by level (each interval's certificate
            # is its own: with companion roots the same table as round by
            # round, ~1/3 of its cost; with Aberth's the nodes start from the
            # base nodes instead of the level before, the same roots to the
            # iteration's tolerance)
            _refine_at_once(todo[bad], nb_arr[bad], [a[bad] for a in nd_arr], step,
                            levels, rounds, nodes, u_lo, h, fam)
            break
        todo = todo[bad]
        new_level = _TABLE_LEVELS[step + 1]
        levels[todo] = new_level
        # refine: the new nodes between the old ones of the refined rows
        Q, rr = 2 ** new_level, 2 ** (new_level - level)
        kk = np.arange(Q + 1)
        fresh = kk % rr != 0
        bnew, dnew = nodes(u_lo + h * (todo[:, None] + kk[fresh][None, :] / Q))
        old_b, old_d = nb_arr[bad], [a[bad] for a in nd_arr]
        nb_arr = np.empty((todo.size, Q + 1))
        nb_arr[:, ::rr], nb_arr[:, fresh] = old_b, bnew
        nd_new = []
        for a_old, a_new in zip(old_d, dnew):
            a = np.empty((todo.size, Q + 1), dtype=a_old.dtype)
            a[:, ::rr], a[:, fresh] = a_old, a_new
            nd_new.append(a)
        nd_arr = nd_new
    # flatten: base interval i owns sub-intervals off[i] .. off[i] + 2**levels[i]
    sizes = 2 ** levels
    off = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    total = int(sizes.sum())
    out = None
    for rows, q, fields in rounds:
        final = np.flatnonzero(sizes[rows] == q)
        if out is None:
            out = [np.empty(total, dtype=f.dtype) for f in fields]
        ar = np.arange(q)
        dest = (off[rows[final]][:, None] + ar).ravel()
        src = (final[:, None] * q + ar).ravel()
        for o, f in zip(out, fields):
            o[dest] = f[src]
    good, k, Rs, clo, chi, zl, dz, r2, ha, hc = out
    tab = dict(u_lo=u_lo, h=h, nb=nb, levels=levels, scale=sizes.astype(float),
               off=off, good=good, k=k, R=Rs, lo=clo, hi=chi, zl=zl, dz=dz, rho2=r2,
               ha=ha, hc=hc, n_nodes=total + 1, pgood=None)
    if pair is not None and pair["good"].any():
        rows = pair["rows"]
        sel = pair["good"] & (levels[rows] == 0)
        dest = off[rows[sel]]
        tab["pgood"] = np.zeros(total, dtype=bool)
        tab["pgood"][dest] = True
        for key in ("pR", "pc", "pdc", "pac", "pcc", "pP", "pdP", "paP", "pcP"):
            a = np.zeros(total, dtype=pair[key].dtype)
            a[dest] = pair[key][sel]
            tab[key] = a
    return tab


def _pair_of_roots(fam, roots, u, b):
    """The top pair of each row of roots (nodes at ``u``, ``b``): ``(m2, m3,
    c, P, dc, dP)``, the second and third largest moduli (every root counted,
    a conjugate pair twice; 0 where there is none), the centre ``c = (r1 +
    r2) / 2`` and product ``P = r1 r2`` of the two roots of largest modulus
    and their slopes in ``u`` (from the roots' :func:`_dominant_slope`).
    ``c`` and ``P`` are smooth in the parameter where the pair turns from
    real to complex, unlike the roots: the warm start of
    :func:`_pair_cells`."""
    m, nd = roots.shape
    mod = np.abs(roots)
    order = np.argsort(-mod, axis=1)
    ms = np.concatenate([np.take_along_axis(mod, order, axis=1), np.zeros((m, 2))], axis=1)
    r1 = roots[np.arange(m), order[:, 0]]
    r2 = roots[np.arange(m), order[:, 1]]
    s1 = _dominant_slope(fam, r1, u, b)
    s2 = _dominant_slope(fam, r2, u, b)
    return (ms[:, 1], ms[:, 2], 0.5 * (r1 + r2), r1 * r2, 0.5 * (s1 + s2),
            s1 * r2 + s2 * r1)


def _pair_table(nb_arr, nd_arr, rows, fam):
    r"""Pair certificates of the base intervals ``rows`` (level 0 of
    :func:`_dominant_table`: ``nb_arr``, ``nd_arr`` their end nodes and node
    data, fields 5-8 of :func:`_pair_of_roots`).

    A separating radius ``R`` between ``m3`` (the larger third modulus of the
    ends) and ``m2`` (the smaller second one), ``R = m3 + f (m2 - m3)`` for
    ``f`` in ``_SEP_FRACTIONS``, is certified when every polynomial of the
    family on the interval (its box widened by ``_BOX_SLACK``, as
    :func:`_certify_intervals`) has exactly ``nd - 2`` zeros in ``|z| < R``
    and none on the circle (:func:`_box_count_ok` with ``k = 2``): then
    exactly two roots lie outside ``R`` for every ``b`` in the interval,
    whether they are a complex pair or two real roots.  The node data are
    warm starts only.  Returns a dict: ``rows``, ``good``, ``pR`` and the
    linear warm-start terms ``pc``, ``pdc``, ``pP``, ``pdP`` of the pair's
    centre and product (:func:`_pair_cells`)."""
    lo = [a[rows, 0] for a in nd_arr]
    hi = [a[rows, 1] for a in nd_arr]
    bl, bh = nb_arr[rows, 0], nb_arr[rows, 1]
    m2 = np.minimum(lo[5], hi[5])
    m3 = np.maximum(lo[6], hi[6])
    sep = (m2 > m3 * (1.0 + 1e-9)) & (m2 > 0)
    eta = _BOX_SLACK * np.maximum(np.abs(bl), np.abs(bh)) + 1e-300
    bm = 0.5 * (bl + bh)
    hw = (0.5 * (bh - bl) + eta) * (1.0 + 4.0 * _U) + _U * np.abs(bm)
    fr = np.asarray(_SEP_FRACTIONS)
    good = np.zeros(rows.size, dtype=bool)
    R = np.ones(rows.size)
    for f in fr:
        todo = np.flatnonzero(sep & ~good)
        if not todo.size:
            break
        Rc = m3[todo] + f * (m2[todo] - m3[todo])
        okc = _box_count_ok(bm[todo], hw[todo], Rc, np.full(todo.size, 2), fam)
        good[todo[okc]] = True
        R[todo[okc]] = Rc[okc]
    h = fam["_h"]
    ac, cc = _hermite_terms(good, lo[7], hi[7], lo[9], hi[9], h)
    aP, cP = _hermite_terms(good, lo[8], hi[8], lo[10], hi[10], h)
    return dict(rows=rows, good=good, pR=R, pc=lo[7], pdc=hi[7] - lo[7], pac=ac, pcc=cc,
                pP=lo[8], pdP=hi[8] - lo[8], paP=aP, pcP=cP)


def _pair_cells(cs, b, j, cen, one, two, fam, tab, tol=_RHO_TOL):
    r"""Certified spectral radius of cells in a pair-certified interval
    (:func:`_pair_table`: exactly two roots outside ``|z| = R`` for every
    ``b`` of the interval), from the Newton iterates ``one``, ``two`` (each
    ``(z, |z|, e)``, ``e`` the radius of an inclusion disc about ``z``) of the
    pair's two warm starts ``c +- sqrt(c^2 - P)`` (:func:`_pair_start`, ``cen``
    the centres ``c``).  Accepted (:func:`_pair_accept`), with ``2 e <= tol
    max(1, rho)``, the cell's ``b`` in the interval and the family's fit
    checked:

    * a disc with ``|Im z_i| > e_i`` outside the circle (``|z_i| - e_i >
      R``): it and its mirror image are disjoint and hold two roots outside
      ``R``, so exactly the two, of modulus ``|z_i| +- e_i``: ``rho = |z_i|``,
      ``e = e_i``;
    * else both discs meet the real axis (``|Im z_i| <= e_i``), are disjoint
      (``|z1 - z2| > e1 + e2``) and lie outside the circle: each holds a
      root, so they hold exactly the two outside ``R``, and ``rho = max_i
      |r_i|`` lies within ``e = max(e1, e2)`` of ``max(|z1|, |z2|)``.

    Where that fails, the discs about the same iterates from ``p`` evaluated
    there, the smaller of the Newton and the Rouche disc (the latter holds
    exactly one root: :func:`analysis.polycluster._direct_discs`; a
    converged iterate's Newton disc is ``nd / 2`` times wider, too wide
    beside the other root of a near-double pair); and where both iterates
    found one root of a real pair, the other is sought from the reflection
    ``2 c - z`` of the converged one about the pair's centre
    (:func:`_newton_pair`).  Returns ``(rho, ok, z, e)``."""
    with np.errstate(all="ignore"):
        R = tab["pR"].take(j)
        (za, ra, ea), (zb, rb, eb) = one, two
        rho, ok, z, e = _pair_accept(za, ra, ea, zb, rb, eb, R, tol)
        bad = np.flatnonzero(~ok)
        if bad.size:  # the discs from an evaluation at the iterates
            csb = [v if isinstance(v, float) else v[bad] for v in cs]
            ee = _tight_discs(np.stack([za[bad], zb[bad]], axis=1), csb, fam)
            ea, eb = ea.copy(), eb.copy()
            ea[bad], eb[bad] = np.fmin(ea[bad], ee[:, 0]), np.fmin(eb[bad], ee[:, 1])
            r2, ok2, z2, e2 = _pair_accept(za[bad], ra[bad], ea[bad], zb[bad], rb[bad],
                                           eb[bad], R[bad], tol)
            rho[bad], z[bad], e[bad], ok[bad] = r2, z2, e2, ok2
        conv_a = 2.0 * ea <= tol * np.maximum(1.0, ra)
        conv_b = 2.0 * eb <= tol * np.maximum(1.0, rb)
        again = np.flatnonzero(~ok & (conv_a | conv_b))
        if again.size:
            zc = np.where(conv_a, za, zb)[again]
            rc = np.where(conv_a, ra, rb)[again]
            ec = np.where(conv_a, ea, eb)[again]
            csa = [v if isinstance(v, float) else v[again] for v in cs]
            zd, rd, ed = _newton_pair(2.0 * cen[again] - zc, csa, fam, tol)
            ed = np.fmin(ed, _tight_discs(zd[:, None], csa, fam)[:, 0])
            r2, ok2, z2, e2 = _pair_accept(zc, rc, ec, zd, rd, ed, R[again], tol)
            rho[again], z[again], e[again], ok[again] = r2, z2, e2, ok2
        ok &= (b >= tab["lo"].take(j)) & (b <= tab["hi"].take(j))
        for col in fam["check"]:  # affine fit of the other varying columns
            ok &= (np.abs(cs[col] - (fam["c0"][col] + b * fam["r"][col]))
                   <= fam["allow"][col])
    return rho, ok, z, e


def _tight_discs(z, cs, fam):
    """Inclusion radii about ``z`` (m, k) of the cells' polynomials (columns
    ``cs``): the smaller of the Newton disc and the Rouche disc, from ``p``
    evaluated at ``z`` (:func:`analysis.polycluster._direct_discs`, every
    row tried)."""
    from .polycluster import _direct_discs

    m = z.shape[0]
    cv = np.empty((m, len(cs)))
    for col, c in enumerate(cs):
        cv[:, col] = c
    return _direct_discs(z, cv, fam["exps"], fam["nd"], fam.get("crel", 0.0),
                         rouche=np.ones(m, dtype=bool))


def _pair_accept(za, ra, ea, zb, rb, eb, R, tol):
    """The acceptance of :func:`_pair_cells` from two iterates and their
    discs: ``(rho, ok, z, e)`` (``ok`` without the interval's range and
    fit checks)."""
    conv_a = 2.0 * ea <= tol * np.maximum(1.0, ra)
    conv_b = 2.0 * eb <= tol * np.maximum(1.0, rb)
    out_a = conv_a & (ra - ea > R)
    out_b = conv_b & (rb - eb > R)
    cx_a = out_a & (np.abs(za.imag) > ea)
    cx_b = out_b & (np.abs(zb.imag) > eb) & ~cx_a
    two = (out_a & out_b & ~cx_a & ~cx_b & (np.abs(za.imag) <= ea)
           & (np.abs(zb.imag) <= eb) & (np.abs(za - zb) > ea + eb))
    rho = np.where(cx_a, ra, np.where(cx_b, rb, np.maximum(ra, rb)))
    e = np.where(cx_a, ea, np.where(cx_b, eb, np.maximum(ea, eb)))
    z = np.where(cx_a | (two & (ra >= rb)) | (~cx_b & ~two & conv_a), za, zb)
    ok = (cx_a | cx_b | two) & (2.0 * e <= tol * np.maximum(1.0, rho))
    return rho, ok, z, e


#: Newton steps of :func:`_pair_cells` before the first check, then up to
#: ``_NEWTON_MAX_ITER`` in all where not converged (README path/human, the
#: 517 cells of its pair interval: both iterates converged on 304 of 394
#: after 4 steps, 383 after 6, 386 after 10).
_PAIR_STEPS = 4


def _newton_pair(z, cs, fam, tol):
    """:func:`_newton_dominant` with ``_PAIR_STEPS`` steps, then the rest of
    ``_NEWTON_MAX_ITER`` on the cells whose disc is not yet within ``tol``."""
    z, rho, e = _newton_dominant(z, cs, fam, _PAIR_STEPS)
    slow = np.flatnonzero(~(2.0 * e <= tol * np.maximum(1.0, rho)))
    if slow.size:
        csl = [c if isinstance(c, float) else c[slow] for c in cs]
        z[slow], rho[slow], e[slow] = _newton_dominant(z[slow], csl, fam,
                                                       _NEWTON_MAX_ITER - _PAIR_STEPS)
    return z, rho, e


def _dominant_slope(fam, z, u, b):
    r"""``dz/du`` of the dominant roots ``z`` at the nodes ``u`` (``b = b_scale
    sinh u``): ``p_b(z) = P0(z) + b P1(z)`` gives ``dz/db = -P1(z) /
    p_b'(z)`` (``P1 = sum r_j z^e_j``) and ``db/du = b_scale cosh u``.  A
    warm start only (inf or nan at a multiple root: its interval then keeps
    the linear start, :func:`_hermite_terms`)."""
    exps = fam["exps"]
    with np.errstate(all="ignore"):
        pw = z[:, None] ** exps[None, :].astype(float)  # z^e_j (0^0 = 1)
        P1 = pw @ fam["r"]
        dcoef = (fam["c0"][None, :] + b[:, None] * fam["r"][None, :]) * exps[None, :]
        dpw = np.where(exps[None, :] > 0, pw / np.where(z == 0, 1.0, z)[:, None], 0.0)
        dp = (dpw * dcoef).sum(axis=1)
        return -P1 / dp * (fam["b_scale"] * np.cosh(u))


def _hermite_terms(good, z0, z1, s0, s1, hu):
    r"""Per interval the terms ``a = m0 - D``, ``c = m1 - D`` of the cubic
    Hermite warm start (:func:`_dominant_chunk`): ``D = z1 - z0``, ``m = hu
    dz/du`` the end slopes in the interval's own coordinate ``w`` (``hu`` its
    width in ``u``).  Zero (the linear start) on the intervals that are not
    certified (their cells take the rescue, whose pair starts read the
    iterate) and where a slope is not finite.

    Measured on the README path/human map: the warm start's relative error
    (median, 90 %) 4.4e-4, 6.8e-4 linear against 6.4e-8, 3.1e-6 cubic; after
    3 Newton steps from it 39 814 cells are accepted against 39 594 after 4
    from the linear start; of the 6 747 radii that move, the 37 that move by
    more than 1e-13 are within 1.5e-15 of 40-digit Newton roots, the linear
    start's 4 steps had left them up to 8.4e-12 away."""
    D = z1 - z0
    with np.errstate(all="ignore"):
        a = s0 * hu - D
        c = s1 * hu - D
    keep = good & np.isfinite(a) & np.isfinite(c)
    return np.where(keep, a, 0.0), np.where(keep, c, 0.0)


def _refine_at_once(todo, old_b, old_d, step, levels, rounds, nodes, u_lo, h, fam):
    """The refinement rounds of :func:`_dominant_table` after round ``step``
    in one: the nodes of the finest level ``_TABLE_LEVELS[-1]`` on the rows
    ``todo`` (their level-``step`` nodes ``old_b``, ``old_d``), every later
    level's sub-intervals certified in one :func:`_certify_intervals` call
    (a level's nodes are every ``2**(L - level)``-th of the finest: the same
    values, ``kk / Q`` exact in binary), then ``levels`` and ``rounds``
    filled as the round-by-round loop fills them (a row takes a level when
    every sub-interval of the level before failed somewhere)."""
    level = _TABLE_LEVELS[step]
    L = _TABLE_LEVELS[-1]
    Q, rr = 2 ** L, 2 ** (L - level)
    kk = np.arange(Q + 1)
    fresh = kk % rr != 0
    bnew, dnew = nodes(u_lo + h * (todo[:, None] + kk[fresh][None, :] / Q))
    nb_arr = np.empty((todo.size, Q + 1))
    nb_arr[:, ::rr], nb_arr[:, fresh] = old_b, bnew
    nd_arr = []
    for a_old, a_new in zip(old_d, dnew):
        a = np.empty((todo.size, Q + 1), dtype=a_old.dtype)
        a[:, ::rr], a[:, fresh] = a_old, a_new
        nd_arr.append(a)
    later = _TABLE_LEVELS[step + 1:]
    lo_b, hi_b, lo_d, hi_d, sizes = [], [], [[] for _ in nd_arr], [[] for _ in nd_arr], []
    for lev in later:
        st = 2 ** (L - lev)  # the level's nodes: every st-th of the finest
        b_l = nb_arr[:, ::st]
        lo_b.append(b_l[:, :-1].ravel())
        hi_b.append(b_l[:, 1:].ravel())
        for i, a in enumerate(nd_arr):
            a_l = a[:, ::st]
            lo_d[i].append(a_l[:, :-1].ravel())
            hi_d[i].append(a_l[:, 1:].ravel())
        sizes.append(todo.size * 2 ** lev)
    out = _certify_intervals(np.concatenate(lo_b), np.concatenate(hi_b),
                             [np.concatenate(x) for x in lo_d],
                             [np.concatenate(x) for x in hi_d], fam)
    zl_all = np.concatenate(lo_d[0])
    dz_all = np.concatenate(hi_d[0]) - zl_all
    if _hermite(fam["nd"]):
        hu = np.concatenate([np.full(n, h / 2 ** lev) for n, lev in zip(sizes, later)])
        ha_all, hc_all = _hermite_terms(out[0], zl_all, zl_all + dz_all,
                                        np.concatenate(lo_d[4]), np.concatenate(hi_d[4]), hu)
    else:
        ha_all = hc_all = np.zeros(zl_all.size, dtype=complex)
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    rows = np.arange(todo.size)  # the rows (into todo) still refined
    for i, lev in enumerate(later):
        q = 2 ** lev
        sl = slice(bounds[i], bounds[i + 1])
        g, k, Rs, clo, chi, r2 = (f[sl] for f in out)
        zl, dz, ha, hc = zl_all[sl], dz_all[sl], ha_all[sl], hc_all[sl]
        # this level's intervals of the rows that reach it
        take = (rows[:, None] * q + np.arange(q)[None, :]).ravel()
        fields = tuple(f[take] for f in (g, k, Rs, clo, chi, zl, dz, r2, ha, hc))
        levels[todo[rows]] = lev
        rounds.append((todo[rows], q, fields))
        bad = ~fields[0].reshape(rows.size, q).all(axis=1)
        if not bad.any():
            break
        rows = rows[bad]


def _dominant_chunk(cs, b, fam, tab, tol=_RHO_TOL):
    r"""Certified spectral radius of a chunk of a one-parameter family.

    ``cs`` the coefficient columns of the chunk (floats where constant over
    the family), ``b`` (m,) the cells' parameter.  Each cell: warm start
    from the table (cubic Hermite in ``u``), ``_first_steps`` Newton steps on the
    dominant root only, then

    * the disc ``|w - z| <= e``, ``e = nd (|p| + gamma S) / (|p'| - gamma
      S')`` (``S``, ``S'`` the sums ``sum |c_j| |z|^{e_j}`` of ``p`` and
      ``p'``, ``gamma = 10 (nd + 1) eps`` the Horner rounding bound) holds a
      root (``p'/p = sum 1/(z - r_i)``); so does its mirror image;
    * the cell's interval certificate says that exactly ``k`` roots lie
      outside ``|z| = R``.  With the disc(s) outside the circle (and
      disjoint from the mirror disc when ``k = 2``), they hold exactly those
      ``k`` roots, so ``|rho - |z|| <= e``.

    Accepted when ``2 e <= tol max(1, rho)``.  Returns ``(rho, ok, z, e,
    j)`` (``j`` the table interval); the cells not accepted go to
    :func:`_dominant_rescue`.
    """
    with np.errstate(all="ignore"):
        if _hermite(fam["nd"]):
            z, j, w = _table_start(b, fam, tab, with_w=True)
            return _dominant_taylor(cs, b, z, j, w, fam, tab, tol)
        z, j = _table_start(b, fam, tab)
        steps = _first_steps(fam["nd"], table=True)
        z, rho, e, st = _newton_dominant(z, cs, fam, steps, step=True)
        for _ in range(_first_steps(fam["nd"]) - steps):
            # one more step where the next one is not yet at the rounding
            # level (a near-double dominant root, where Newton is slower): up
            # to as many steps there as from the linear start
            more = np.flatnonzero(~(np.abs(st) <= _STEP_MORE * rho))
            if not more.size:
                break
            csm = [c if isinstance(c, float) else c[more] for c in cs]
            z[more], rho[more], e[more], st[more] = _newton_dominant(z[more], csm, fam, 1,
                                                                     step=True)
        ok = _interval_ok(cs, b, z, rho, e, j, fam, tab, tol)
    return rho, ok, z, e, j


def _dominant_taylor(cs, b, z, j, w, fam, tab, tol):
    r""":func:`_dominant_chunk` above core degree ``_DOM_MAX_DEGREE`` (the
    cubic warm start): the disc of the last Newton step by Taylor's bound
    (:func:`analysis.polystab._step_disc`: about ``z' = fl(z - step)`` from
    ``p(z)``, ``p'(z)`` and ``S``, ``S'`` at ``|z|``, with ``|p''| <= nd (nd -
    1) S(rho) / |z|^2``), not from an evaluation at ``z'``: two evaluations of
    ``p`` and ``p'`` a cell for its two steps instead of three.  The iterates
    are the same as :func:`_newton_dominant`'s; a cell takes up to
    ``_first_steps(nd)`` steps in all where the next step is estimated above
    ``_STEP_MORE |z|`` (quadratic convergence: ``|s_{k+1}| ~ |s_k|^3 /
    |s_{k-1}|^2`` from the last two steps, where the evaluation at ``z'``
    gave the step itself).  The certificate is :func:`_dominant_chunk`'s
    with this disc: it holds a root (its own theorem), the rest unchanged.
    The cells of a pair-certified interval (:func:`_pair_table`) take
    :func:`_pair_cells` where this is not accepted."""
    nd, m = fam["nd"], z.size
    steps = _first_steps(nd, table=True)
    pg = tab.get("pgood")
    pc = np.flatnonzero(pg.take(j)) if pg is not None else np.zeros(0, dtype=np.int64)
    csx = cs
    if pc.size:
        # a pair interval's cells (never accepted by the dominant start: its
        # k-certificate failed): Newton from the pair's two starts instead,
        # the second start as rows appended to the chunk (the same calls)
        cen, sq = _pair_start(tab, j[pc], w[pc])
        z = z.copy()
        z[pc] = cen + sq
        z = np.concatenate([z, cen - sq])
        csx = [c if isinstance(c, float) else np.concatenate([c, c[pc]]) for c in cs]
        prow = np.zeros(z.size, dtype=bool)
        prow[pc] = True
        prow[m:] = True
    z, rho, e, s_prev, s_last = _newton_taylor(z, csx, fam, steps)
    normal = _first_steps(nd) - steps
    for it in range(_NEWTON_MAX_ITER - steps if pc.size else normal):
        # one more step where the next one is not yet at the rounding level
        # (a near-double dominant root, where Newton is slower); a pair's
        # rows up to _NEWTON_MAX_ITER steps
        flag = ~(s_last * (s_last / s_prev) ** 2 <= _STEP_MORE * rho)
        if pc.size:
            flag &= prow | (it < normal)
        more = np.flatnonzero(flag)
        if not more.size:
            break
        csm = [c if isinstance(c, float) else c[more] for c in csx]
        s_prev[more] = s_last[more]
        z[more], rho[more], e[more], _, s_last[more] = _newton_taylor(z[more], csm, fam, 1)
    ok = _interval_ok(cs, b, z[:m], rho[:m], e[:m], j, fam, tab, tol)
    if pc.size:
        csp = [c if isinstance(c, float) else c[pc] for c in cs]
        rp, okp, zp, ep = _pair_cells(csp, b[pc], j[pc], cen, (z[pc], rho[pc], e[pc]),
                                      (z[m:], rho[m:], e[m:]), fam, tab, tol)
        # the pair's iterates also where not accepted: the rescue's pair
        # starts (:func:`analysis.polycluster.pair_starts`) about them
        z, rho, e = z[:m], rho[:m], e[:m]
        rho[pc], z[pc], e[pc], ok[pc] = rp, zp, ep, okp
    return rho, ok, z, e, j


def _pair_start(tab, j, w):
    """The pair's centre ``c`` and ``sqrt(c^2 - P)`` at the cells (interval
    ``j``, coordinate ``w``): cubic Hermite in ``u`` of the ends' centres and
    products and their slopes (:func:`_pair_of_roots`, :func:`_hermite_terms`)."""
    v = 1.0 - w
    c = tab["pc"].take(j) + w * (tab["pdc"].take(j) + v * (
        tab["pac"].take(j) * v - tab["pcc"].take(j) * w))
    P = tab["pP"].take(j) + w * (tab["pdP"].take(j) + v * (
        tab["paP"].take(j) * v - tab["pcP"].take(j) * w))
    with np.errstate(all="ignore"):
        return c, np.sqrt(c * c - P)


def _newton_taylor(z, cs, fam, steps):
    """``steps >= 1`` Newton steps from ``z``; returns ``(z, |z|, e, s1, s2)``:
    ``e`` the radius of :func:`analysis.polystab._step_disc` about the final
    ``z`` (from the last step's ``p``, ``p'`` and ``S``, ``S'`` at the point
    it started from), ``s1``, ``s2`` the moduli of the last two steps
    (``s1`` nan after one step)."""
    exps = fam["exps"]
    csc = [c if isinstance(c, float) else c.astype(complex) for c in cs]
    s1 = None
    for _ in range(steps):
        p, dp = _sparse_horner(z, csc, exps)
        st = p / dp
        z0, z = z, z - st
        s1 = np.abs(st) if s1 is None else s2
        s2 = np.abs(st)
    if steps == 1:
        s1 = np.full(z.shape, np.nan)
    az0 = np.abs(z0)
    S, dS = _sparse_horner(az0, [abs(c) for c in cs], exps)
    e = _step_disc(np.abs(dp), az0, s2, S, dS, fam["nd"], fam.get("crel", 0.0))
    return z, np.abs(z), e, s1, s2


def _table_start(b, fam, tab, with_w=False):
    """The table's warm start of the cells at parameters ``b``: ``(z, j)``,
    ``j`` the table interval, ``z`` the cubic Hermite interpolant in ``u``
    of the interval's end roots and slopes, ``z0 + w (D + (1 - w) (a (1 -
    w) - c w))`` with ``D = z1 - z0`` (:func:`_hermite_terms`), or the
    linear one (:func:`_hermite`)."""
    m = b.size
    with np.errstate(all="ignore"):
        if tab["nb"] > 1:
            t = (np.arcsinh(b * (1.0 / fam["b_scale"])) - tab["u_lo"]) * (1.0 / tab["h"])
            i0 = np.clip(t.astype(np.int64), 0, tab["nb"] - 1)
            sc = tab["scale"].take(i0)
            t = (t - i0) * sc
            s = np.minimum(np.maximum(t, 0.0).astype(np.int64), sc.astype(np.int64) - 1)
            j = tab["off"].take(i0) + s
            w = t - s
        else:
            j = np.zeros(m, dtype=np.int64)
            w = np.zeros(m)
        if _hermite(fam["nd"]):
            v = 1.0 - w
            z = tab["zl"].take(j) + w * (tab["dz"].take(j) + v * (
                tab["ha"].take(j) * v - tab["hc"].take(j) * w))
        else:
            z = tab["zl"].take(j) + w * tab["dz"].take(j)
    return (z, j, w) if with_w else (z, j)


#: Relative size of the next Newton step below which the table route's
#: iterate takes no further step before its check (:func:`_dominant_chunk`).
_STEP_MORE = 1e-15


def _newton_dominant(z, cs, fam, steps, step=False):
    """``steps`` Newton steps from ``z``; returns ``(z, |z|, e)`` (the disc
    radius of :func:`_disc_bound` at the final ``z``), with ``step`` also
    the next Newton step ``p/p'`` there."""
    exps = fam["exps"]
    # complex copies of the varying columns: complex-complex arithmetic is
    # ~2x faster in numpy than mixed complex-real
    csc = [c if isinstance(c, float) else c.astype(complex) for c in cs]
    for _ in range(steps):
        p, dp = _sparse_horner(z, csc, exps)
        z = z - p / dp
    p, dp = _sparse_horner(z, csc, exps)
    rho, e = _disc_bound(z, p, dp, cs, fam)
    if step:
        with np.errstate(all="ignore"):
            return z, rho, e, p / dp
    return z, rho, e


def _interval_ok(cs, b, z, rho, e, j, fam, tab, tol):
    """The conditions of :func:`_dominant_chunk` with interval ``j``."""
    k = np.where(np.abs(z.imag) > e, 2, 1)
    ok = ((2.0 * e <= tol * np.maximum(1.0, rho)) & tab["good"].take(j)
          & (k == tab["k"].take(j)) & (rho - e > tab["R"].take(j))
          & (b >= tab["lo"].take(j)) & (b <= tab["hi"].take(j)))
    for col in fam["check"]:  # affine fit of the other varying columns
        ok &= np.abs(cs[col] - (fam["c0"][col] + b * fam["r"][col])) <= fam["allow"][col]
    return ok


def _dominant_rescue(cs, b, z, e, j, fam, tab, tol=_RHO_TOL):
    """Second chance for the cells :func:`_dominant_chunk` did not accept.

    Batched over the whole group: the cells whose disc is still too wide
    take more Newton steps (``_NEWTON_MAX_ITER`` in all; slow near a double
    root) and the interval conditions again; up to core degree
    ``_DOM_MAX_DEGREE`` every converged cell still not accepted gets a
    certificate of its own (:func:`_cell_certificates`, Schur-Cohn).  Above
    it (``late``: the argument principle on 256, then 2048 samples) that
    certificate is left to the caller, who first tries the cluster stage
    (:func:`analysis.polycluster._cluster_radius`: the delay ring's
    crossings, Rouche, then the argument principle), which decides most
    such cells at a fraction of the cost (the path/human map: all of its
    90, for which the per-cell counts spent 2.3 ms and decided 7).
    Returns ``(rho, ok, z, e)``, the iterates and disc radii after the
    steps (for the late certificates).
    """
    with np.errstate(all="ignore"):
        rho = np.abs(z)
        ok = np.zeros(z.size, dtype=bool)
        slow = np.flatnonzero(~(2.0 * e <= tol * np.maximum(1.0, rho)))
        if slow.size:
            e = e.copy()
            csl = [c if isinstance(c, float) else c[slow] for c in cs]
            zs, rho[slow], e[slow] = _newton_dominant(
                z[slow], csl, fam, _NEWTON_MAX_ITER - _first_steps(fam["nd"], table=True))
            z = z.copy()
            z[slow] = zs
            ok[slow] = _interval_ok(csl, b[slow], zs, rho[slow], e[slow], j[slow], fam,
                                    tab, tol)
        if fam["nd"] <= _DOM_MAX_DEGREE:
            _late_certificates(cs, rho, z, e, j, ok, fam, tab, tol)
    return rho, ok, z, e


def _late_certificates(cs, rho, z, e, j, ok, fam, tab, tol=_RHO_TOL, rows=None):
    """:func:`_cell_certificates` for the converged cells (``2 e <= tol
    max(1, rho)``) among ``rows`` (all when None) not yet ``ok``; sets
    ``ok`` in place where they hold (``cs`` the columns of every cell)."""
    with np.errstate(all="ignore"):
        conv = 2.0 * e <= tol * np.maximum(1.0, rho)
    sel = conv & ~ok
    if rows is not None:
        keep = np.zeros(sel.size, dtype=bool)
        keep[rows] = True
        sel &= keep
    idx = np.flatnonzero(sel)
    if idx.size:
        k = np.where(np.abs(z.imag) > e, 2, 1)
        ok[idx] = _cell_certificates([c if isinstance(c, float) else c[idx] for c in cs],
                                     rho[idx], e[idx], k[idx],
                                     tab["rho2"].take(j[idx]), fam)


def _cell_certificates(cs, rho, e, k, rho2, fam):
    """Per-cell certificate: exactly ``k`` roots outside ``|z| = R``.

    ``R`` between the next radius of the table (``rho2``) and the disc's
    inner edge ``rho - e``; :func:`analysis.polystab._schur_cohn_point` on the cell's own
    polynomial, two radii tried (above core degree ``_DOM_MAX_DEGREE``,
    where that recursion's rounding bound is too wide, the argument
    principle, :func:`_winding_ok`).  True where it holds (see
    :func:`_dominant_chunk` for the conclusion).
    """
    nd, exps = fam["nd"], fam["exps"]
    ok = np.zeros(rho.size, dtype=bool)
    inner = rho - e
    for frac in (0.5, 0.25):
        todo = np.flatnonzero(~ok)
        if not todo.size:
            break
        R = rho2[todo] + frac * (inner[todo] - rho2[todo])
        if nd > _DOM_MAX_DEGREE:  # the argument principle (Schur-Cohn's bound too wide)
            a = np.zeros((todo.size, nd + 1))
            dev = np.zeros((todo.size, nd + 1))
            g = 10.0 * (nd + 1) * np.finfo(float).eps + fam.get("crel", 0.0)
            with np.errstate(all="ignore"):
                for c, ex in zip(cs, exps):
                    ex = int(ex)
                    cv = c if isinstance(c, float) else c[todo]
                    a[:, ex] = cv * R ** ex
                    dev[:, ex] = (g + (ex + 4) * _U) * np.abs(a[:, ex]) * (1.0 + 8.0 * _U)
            okc = _winding_ok(a, dev, nd - k[todo])
            ok[todo] = okc & (inner[todo] > R) & (R > 0)
            continue
        X0 = np.zeros((nd + 1, todo.size))
        Rad = np.zeros((nd + 1, todo.size))
        for c, ex in zip(cs, exps):
            ex = int(ex)
            cv = c if isinstance(c, float) else c[todo]
            X0[ex] = cv * R ** ex
            Rad[ex] = ((ex + 4) * _U + fam.get("crel", 0.0)) * np.abs(X0[ex])
        count, okc = _pr._schur_cohn_point(X0, Rad, nd)
        ok[todo] = okc & (count == nd - k[todo]) & (inner[todo] > R) & (R > 0)
    return ok


def _one_parameter_family(stats, cols, nd, chunk):
    """Fit ``c(b) = c0 + b r`` to the group's core coefficients.

    ``b`` is the varying coefficient column of largest magnitude (for the
    closed forms: ``T a`` times a whole number); ``r`` and ``c0`` come from
    the cells where it is smallest and largest (``chunk(i)``: coefficients
    of chunk ``i``, see :func:`_pivot_stats`); the other varying columns
    must follow the fit to ``allow`` (64 ulp of the column's scale), which is
    checked cell by cell (``check``).  Returns the family as a dict.
    """
    cmin, cmax = stats["min"][cols], stats["max"][cols]
    var = np.flatnonzero(cmin != cmax)
    scale = np.maximum(np.abs(cmin), np.abs(cmax))
    t = cols.size
    if var.size == 0:
        piv = None
        c0 = cmin.copy()
        r = np.zeros(t)
        b_lo = b_hi = 0.0
        b_scale = 1.0
    else:
        piv = int(var[np.argmax(scale[var])])
        rlo, rhi, minpos = _pivot_stats(stats, int(cols[piv]), chunk)
        rlo, rhi = rlo[cols], rhi[cols]
        b_lo, b_hi = float(cmin[piv]), float(cmax[piv])
        r = (rhi - rlo) / (b_hi - b_lo)
        r[piv] = 1.0
        const = cmin == cmax
        r[const] = 0.0
        c0 = rlo - r * b_lo
        c0[piv] = 0.0
        c0[const] = cmin[const]
        b_scale = 0.5 * minpos
    allow = 64.0 * _U * scale
    allow[[j for j in range(t) if j == piv or cmin[j] == cmax[j]]] = 0.0
    check = [int(j) for j in var if j != piv]
    exps = nd - cols
    return dict(piv=piv, c0=c0, r=r, b_lo=b_lo, b_hi=b_hi, b_scale=b_scale,
                allow=allow, check=check, cols=cols, exps=exps, nd=nd)


def _columns(cvals, fam):
    """Coefficient columns of a chunk: floats where constant in the family."""
    out = []
    for j in range(cvals.shape[1]):
        if fam["r"][j] == 0.0 and fam["allow"][j] == 0.0 and j != fam["piv"]:
            out.append(float(fam["c0"][j]))
        else:
            out.append(np.ascontiguousarray(cvals[:, j]))
    return out


def _fits_family(cvals, fam, max_fraction=0.01):
    """True when at most ``max_fraction`` of the cells violate the fit."""
    if not fam["check"]:
        return True
    b = cvals[:, fam["piv"]]
    bad = np.zeros(b.size, dtype=bool)
    for j in fam["check"]:
        bad |= np.abs(cvals[:, j] - (fam["c0"][j] + b * fam["r"][j])) > fam["allow"][j]
    return bool(bad.mean() <= max_fraction)


def _column_stats(stats, co):
    """Update the group's per-column minima and maxima with a chunk."""
    if hasattr(co, "cols"):  # analysis.polyradius._Rows: the other columns are 0
        cmin, cmax = np.zeros(co.shape[1]), np.zeros(co.shape[1])
        v = co.vals
        cmin[co.cols] = [v[:, j].min() for j in range(v.shape[1])]
        cmax[co.cols] = [v[:, j].max() for j in range(v.shape[1])]
    else:
        v = co
        cmin = np.array([co[:, j].min() for j in range(co.shape[1])])
        cmax = np.array([co[:, j].max() for j in range(co.shape[1])])
    if _prof._REC is not None:  # two reductions per column
        _prof.work("r", 2 * v.size, 2 * v.shape[1])
    if stats is None:
        return dict(min=cmin, max=cmax, chunk_min=[cmin], chunk_max=[cmax])
    stats["min"] = np.minimum(stats["min"], cmin)
    stats["max"] = np.maximum(stats["max"], cmax)
    stats["chunk_min"].append(cmin)
    stats["chunk_max"].append(cmax)
    return stats


def _pivot_stats(stats, col, chunk):
    """Rows at the smallest and largest value of column ``col`` and its
    smallest nonzero magnitude; ``chunk(i)`` returns the coefficients of
    chunk ``i``."""
    imin = int(np.argmin([c[col] for c in stats["chunk_min"]]))
    imax = int(np.argmax([c[col] for c in stats["chunk_max"]]))
    co = chunk(imin)
    row_min = co[np.argmin(co[:, col])].copy()
    co = chunk(imax)
    row_max = co[np.argmax(co[:, col])].copy()
    minpos = math.inf
    for i in range(len(stats["chunk_min"])):
        if stats["chunk_min"][i][col] <= 0 <= stats["chunk_max"][i][col]:
            a = np.abs(chunk(i)[:, col])  # one contiguous copy
            a[a == 0] = np.inf
            minpos = min(minpos, float(a.min()))
        else:
            minpos = min(minpos, float(np.abs(stats["chunk_min"][i][col])),
                         float(np.abs(stats["chunk_max"][i][col])))
    return row_min, row_max, minpos
