r"""The cells of the one-parameter table route (:mod:`analysis.polytable`).

Per chunk of cells (:func:`_dominant_chunk`): the table's warm start
(:func:`_table_start`), Newton on the dominant root only
(:func:`_newton_dominant`; above core degree ``_DOM_MAX_DEGREE`` the last
step's disc by Taylor's bound, :func:`_dominant_taylor`,
:func:`_newton_taylor`), accepted by its inclusion disc and the interval's
certificate (:func:`_interval_ok`); the cells of a pair-certified interval
by :func:`analysis.polypair._pair_cells`.  A second chance for the cells
left (:func:`_dominant_rescue`: more Newton steps; a certificate of the
cell's own, :func:`_late_certificates`, :func:`_cell_certificates`).

References: M. Marden, Geometry of Polynomials, 2nd ed., 1966 (Schur-Cohn);
P. Henrici, Applied and Computational Complex Analysis I, 1974 (argument
principle, inclusion discs).
"""

from __future__ import annotations

import numpy as np

from .polypair import _pair_cells, _pair_start
from .polystab import (
    _NEWTON_MAX_ITER,
    _RHO_TOL,
    _U,
    _disc_bound,
    _sparse_horner,
    _step_disc,
)
from .polytable import _DOM_MAX_DEGREE, _first_steps, _hermite, _pr, _winding_ok

__all__ = []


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
        extra = _first_steps(fam["nd"]) - steps
        # the next step p/p' only where more steps may follow (a complex
        # division a cell: ~3 ns, 0.12 ms of the README path/perfect map)
        z, rho, e, *st = _newton_dominant(z, cs, fam, steps, step=extra > 0)
        st = st[0] if st else None
        for _ in range(extra):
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
    :func:`_pair_cells` where this is not accepted.

    The disc's magnitude sums ``S``, ``S'`` come from the table's bounds per
    bin (:func:`_magnitude_table`, one lookup a cell instead of a sparse
    Horner evaluation of ``|c_k|`` at ``|z|``) where the cell's ``|z|`` is
    below its bin's ``A``; the pair's rows take their own.  The disc from a
    bound is at least the one from the sums (every operation of
    :func:`analysis.polystab._step_disc` is monotone in ``S``, ``S'``, and
    so is its rounding), so a cell accepted with it, whose iterate is real
    or more than ``e`` off the real axis, is accepted with the sums' disc
    too (:func:`_interval_ok`'s conditions are monotone in ``e`` there);
    every other cell takes the sums' disc (:func:`_exact_discs`): the
    same cells are accepted with the same radii as from the sums, and the
    returned ``e`` of an accepted cell may be the bound's (a valid, wider
    disc).  README path/human map, its 5 chunks (alternating in one
    process, min of 40, load 8): 12.3 / 9.6 -> 9.6 / 9.1 ms; 1 147 of 42 686
    row evaluations (the pair's rows) took their own sums, 0 cells a second
    disc."""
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
    # the magnitude sums' bounds per table bin (the pair's rows: their own)
    if "mag" not in tab:
        tab["mag"] = _magnitude_table(fam, tab)
    bins = j * _MAG_BINS + np.minimum((w * _MAG_BINS).astype(np.int64), _MAG_BINS - 1)
    if pc.size:
        bins[pc] = -1
        bins = np.concatenate([bins, np.full(z.size - m, -1, dtype=np.int64)])
    z, rho, e, s_prev, s_last, parts = _newton_taylor(z, csx, fam, steps, (bins, *tab["mag"]),
                                                      parts=True)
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
        z[more], rho[more], e[more], _, s_last[more], pm = _newton_taylor(
            z[more], csm, fam, 1, (bins[more], *tab["mag"]), parts=True)
        for a, x in zip(parts, pm):
            a[more] = x
    ok = _interval_ok(cs, b, z[:m], rho[:m], e[:m], j, fam, tab, tol)
    # the disc from the cells' own sums wherever the bound's could decide
    # otherwise: not accepted, or a complex iterate within e of the real axis
    # (its k); elsewhere acceptance holds with it as with the bound's (every
    # condition of _interval_ok is monotone in e there): the same cells
    redo = np.flatnonzero((bins[:m] >= 0) & (~ok | ((z.imag[:m] != 0.0)
                                                    & ~(np.abs(z.imag[:m]) > e[:m]))))
    if redo.size:
        e[redo] = _exact_discs(cs, [a[:m] for a in parts], redo, fam)
        ok[redo] = _interval_ok([c if isinstance(c, float) else c[redo] for c in cs], b[redo],
                                z[redo], rho[redo], e[redo], j[redo], fam, tab, tol)
    if pc.size:
        csp = [c if isinstance(c, float) else c[pc] for c in cs]
        rp, okp, zp, ep = _pair_cells(csp, b[pc], j[pc], cen, (z[pc], rho[pc], e[pc]),
                                      (z[m:], rho[m:], e[m:]), fam, tab, tol)
        # the pair's iterates also where not accepted: the rescue's pair
        # starts (:func:`analysis.polycluster.pair_starts`) about them
        z, rho, e = z[:m], rho[:m], e[:m]
        rho[pc], z[pc], e[pc], ok[pc] = rp, zp, ep, okp
    return rho, ok, z, e, j


def _newton_taylor(z, cs, fam, steps, sb=None, parts=False):
    """``steps >= 1`` Newton steps from ``z``; returns ``(z, |z|, e, s1, s2)``:
    ``e`` the radius of :func:`analysis.polystab._step_disc` about the final
    ``z`` (from the last step's ``p``, ``p'`` and ``S``, ``S'`` at the point
    it started from), ``s1``, ``s2`` the moduli of the last two steps
    (``s1`` nan after one step).  With ``sb`` (:func:`_magnitude_sums`' bins
    and table) ``S``, ``S'`` are its upper bounds where they apply, so ``e``
    is at least the radius from the sums themselves; with ``parts`` also
    ``(|p'|, |z0|, s2)`` of the last step (:func:`_exact_discs`)."""
    exps = fam["exps"]
    csc = [c if isinstance(c, float) else c.astype(complex) for c in cs]
    s1 = s2 = None
    for _ in range(steps):
        p, dp = _sparse_horner(z, csc, exps)
        st = p / dp
        z0, z = z, z - st
        s1 = np.abs(st) if s1 is None else s2
        s2 = np.abs(st)
    if steps == 1:
        s1 = np.full(z.shape, np.nan)
    az0 = np.abs(z0)
    adp = np.abs(dp)
    if sb is None:
        S, dS = _sparse_horner(az0, [abs(c) for c in cs], exps)
    else:
        S, dS = _magnitude_sums(az0, cs, exps, *sb)
    e = _step_disc(adp, az0, s2, S, dS, fam["nd"], fam.get("crel", 0.0))
    if parts:
        return z, np.abs(z), e, s1, s2, (adp, az0, s2)
    return z, np.abs(z), e, s1, s2


#: Bins a table interval is split into (in its coordinate ``w``) for the
#: magnitude sums' bounds (:func:`_magnitude_table`).
_MAG_BINS = 8

#: Relative margin above the warm start's modulus of a bin's ``A``.
_MAG_MARGIN = 2.0 ** -12


def _magnitude_table(fam, tab):
    r"""Upper bounds of the magnitude sums ``S(a) = sum_k |c_k| a^{e_k}`` and
    ``S'(a) = sum_k e_k |c_k| a^{e_k - 1}`` per bin of every table interval,
    for the cells of the interval whose coefficients pass its checks.

    Bin ``q`` of interval ``j`` (``w`` in ``[q, q + 1] / _MAG_BINS``):
    ``A`` the largest modulus of the warm start (:func:`_table_start`) at
    the bin's ends and middle, times ``1 + _MAG_MARGIN`` (a cell uses the
    bound only where its ``|z0| <= A``: the choice of ``A`` sets how many
    do, not the bound's validity).  ``C_k`` bounds ``|c_k|`` for every cell
    the interval accepts (:func:`_interval_ok`: ``lo <= b <= hi`` and the
    computed fit ``|c_k - fl(c0_k + fl(b r_k))| <= allow_k``): ``|c0_k + b
    r_k|`` is convex in ``b``, at most its larger value at ``lo``, ``hi``;
    the fit's own rounding adds at most ``u (|c0_k| + 2 |b r_k|) + 2 u
    allow_k`` and the ends' evaluation as much again, all inside ``C_k =
    (max_ends |fl(c0_k + fl(b r_k))| + allow_k + 4 u (|c0_k| + 2 b_max
    |r_k|)) (1 + 8 u)``; the pivot column is ``b`` itself (``C = b_max =
    max(|lo|, |hi|)``), a constant column its value.  Then ``S(a) <= sum_k
    C_k A^{e_k}`` for ``a <= A`` (every term increasing in ``a``), and the
    sums as computed (:func:`analysis.polystab._sparse_horner` of
    nonnegative terms, fewer than 1e3 roundings: relative error below 1e-12)
    lie below the computed bound times ``1 + 4e-12``.  Returns ``(A, S,
    dS)`` over the ``n_intervals * _MAG_BINS`` bins."""
    from .polystab import _sparse_horner as _horner

    Q = _MAG_BINS
    n = tab["zl"].size
    w = np.linspace(0.0, 1.0, 2 * Q + 1)  # bin ends and middles
    v = 1.0 - w
    zl, dz = tab["zl"][:, None], tab["dz"][:, None]
    ha, hc = tab["ha"][:, None], tab["hc"][:, None]
    with np.errstate(all="ignore"):
        zs = np.abs(zl + w * (dz + v * (ha * v - hc * w)))  # (n, 2Q + 1)
        A = np.maximum(np.maximum(zs[:, 0:-1:2], zs[:, 1::2]), zs[:, 2::2])
        A = (A * (1.0 + _MAG_MARGIN)).ravel()
        lo, hi = tab["lo"], tab["hi"]
        bmax = np.maximum(np.abs(lo), np.abs(hi))
        cols = []
        for k in range(fam["c0"].size):
            c0, r, al = fam["c0"][k], fam["r"][k], fam["allow"][k]
            if k == fam["piv"]:
                C = bmax
            elif r == 0.0 and al == 0.0:
                C = abs(float(c0))
            else:
                ends = np.maximum(np.abs(c0 + lo * r), np.abs(c0 + hi * r))
                C = (ends + al + 4.0 * _U * (abs(c0) + 2.0 * bmax * abs(r))) * (1.0 + 8.0 * _U)
            cols.append(C if isinstance(C, float) else np.repeat(C, Q))
        S, dS = _horner(A, cols, fam["exps"])
        bad = ~(np.isfinite(S) & np.isfinite(dS) & np.isfinite(A))
        A[bad] = -1.0  # no cell uses a bin without a finite bound
        return A, S * (1.0 + 4e-12), dS * (1.0 + 4e-12)


def _magnitude_sums(az, cs, exps, bins, A, Sb, dSb):
    """``S``, ``S'`` at ``az`` (the cells' ``|z0|``, bins ``bins``, -1 for
    none): the bin's bounds (:func:`_magnitude_table`) where ``az <= A``,
    else the sums of the cells' own ``|c_k|``."""
    b0 = np.maximum(bins, 0)
    use = (bins >= 0) & (az <= A.take(b0))
    S = Sb.take(b0)
    dS = dSb.take(b0)
    own = np.flatnonzero(~use)
    if own.size:
        S[own], dS[own] = _sparse_horner(
            az[own], [abs(c) if isinstance(c, float) else np.abs(c[own]) for c in cs], exps)
    return S, dS


def _exact_discs(cs, parts, rows, fam):
    """:func:`analysis.polystab._step_disc` from the cells' own magnitude
    sums on ``rows`` (``parts`` from :func:`_newton_taylor`)."""
    adp, az0, s2 = (x[rows] for x in parts)
    S, dS = _sparse_horner(az0, [abs(c) if isinstance(c, float) else np.abs(c[rows])
                                 for c in cs], fam["exps"])
    return _step_disc(adp, az0, s2, S, dS, fam["nd"], fam.get("crel", 0.0))


def _table_start(b, fam, tab, with_w=False):
    """The table's warm start of the cells at parameters ``b``: ``(z, j)``,
    ``j`` the table interval, ``z`` the cubic Hermite interpolant in ``u``
    of the interval's end roots and slopes, ``z0 + w (D + (1 - w) (a (1 -
    w) - c w))`` with ``D = z1 - z0`` (:func:`_hermite_terms`), or the
    linear one (:func:`_hermite`)."""
    m = b.size
    with np.errstate(all="ignore"):
        if tab["nb"] > 1:
            # t = (asinh(b / b_scale) - u_lo) / h, i0 = clip(int(t), 0, nb - 1),
            # in place (the same operations)
            t = np.multiply(b, 1.0 / fam["b_scale"])
            np.arcsinh(t, out=t)
            np.subtract(t, tab["u_lo"], out=t)
            np.multiply(t, 1.0 / tab["h"], out=t)
            i0 = t.astype(np.int64)
            np.maximum(i0, 0, out=i0)
            np.minimum(i0, tab["nb"] - 1, out=i0)
            t -= i0
            # a base interval of one sub-interval (scale 1): t (t - i0) * 1 is
            # exact, its sub-interval s = 0 (min(max(t, 0), 1 - 1)), so j =
            # off[i0], w = t; the refined ones (levels > 0) as
            # s = min(int(max(t sc, 0)), sc - 1), j = off[i0] + s, w = t sc - s
            fine = tab.get("refined")  # the refined base intervals (None: all)
            if fine is None:
                j = tab["off"].take(i0)
                r = np.arange(m)
            elif fine.size <= _FEW_REFINED:
                # off[i] = i + the sub-intervals beyond one of the refined
                # base intervals before i: integer compares instead of two
                # gathers (numpy's take: ~13 instructions an element)
                j = i0.copy()
                at = None
                for rb in fine.tolist():
                    np.add(j, int(tab["scale"][rb]) - 1, out=j, where=i0 > rb)
                    at = i0 == rb if at is None else at | (i0 == rb)
                r = None if at is None else np.flatnonzero(at)
            else:
                j = tab["off"].take(i0)
                isref = np.zeros(tab["nb"], dtype=bool)
                isref[fine] = True
                r = np.flatnonzero(isref.take(i0))
            if r is not None and r.size:
                sc = tab["scale"].take(i0[r])
                tr = t[r] * sc
                s = np.minimum(np.maximum(tr, 0.0).astype(np.int64),
                               sc.astype(np.int64) - 1)
                j[r] += s
                t[r] = tr - s
            w = t
        else:
            j = np.zeros(m, dtype=np.int64)
            w = np.zeros(m)
        if _hermite(fam["nd"]):
            v = 1.0 - w
            z = tab["zl"].take(j) + w * (tab["dz"].take(j) + v * (
                tab["ha"].take(j) * v - tab["hc"].take(j) * w))
        else:
            z = tab["dz"].take(j)
            np.multiply(z, w, out=z)  # zl + w dz
            np.add(z, tab["zl"].take(j), out=z)
    return (z, j, w) if with_w else (z, j)


#: Most refined base intervals for which :func:`_table_start` finds a cell's
#: sub-interval by compares (more: by gathers from the table).
_FEW_REFINED = 4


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
        # z - p / p' into p's own array (the same operations; the caller's z
        # is never written)
        z = np.subtract(z, np.divide(p, dp, out=p), out=p)
    p, dp = _sparse_horner(z, csc, exps)
    rho, e = _disc_bound(z, p, dp, cs, fam)
    if step:
        with np.errstate(all="ignore"):
            return z, rho, e, p / dp
    return z, rho, e


def _interval_ok(cs, b, z, rho, e, j, fam, tab, tol):
    """The conditions of :func:`_dominant_chunk` with interval ``j``."""
    # k = 2 where |Im z| > e, else 1, equal to a certified interval's k: one
    # gather of kgood (k where certified, else 0)
    kg = tab.get("kgood")
    if kg is None:
        kg = np.where(tab["good"], tab["k"], 0).astype(np.int8)
    kc = np.greater(np.abs(z.imag), e).astype(np.int8)
    kc += 1
    ok = kc == kg.take(j)
    ok &= 2.0 * e <= tol * np.maximum(1.0, rho)
    ok &= rho - e > tab["R"].take(j)
    ok &= b >= tab["lo"].take(j)
    ok &= b <= tab["hi"].take(j)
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


#: Separating radii of :func:`_cell_certificates`, as fractions of the way
#: from the table's next radius to the disc's inner edge.
_CELL_FRACTIONS = (0.5, 0.25)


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
    if nd <= _DOM_MAX_DEGREE and rho.size:
        # both radii in one Schur-Cohn call (each column's count is its own:
        # the same verdicts as the second radius tried where the first fails)
        m = rho.size
        R = np.concatenate([rho2 + f * (inner - rho2) for f in _CELL_FRACTIONS])
        X0 = np.zeros((nd + 1, R.size))
        Rad = np.zeros((nd + 1, R.size))
        for c, ex in zip(cs, exps):
            ex = int(ex)
            cv = c if isinstance(c, float) else np.tile(c, len(_CELL_FRACTIONS))
            X0[ex] = cv * R ** ex
            Rad[ex] = ((ex + 4) * _U + fam.get("crel", 0.0)) * np.abs(X0[ex])
        count, okc = _pr._schur_cohn_point(X0, Rad, nd)
        kk = np.tile(k, len(_CELL_FRACTIONS))
        good = (okc & (count == nd - kk) & (np.tile(inner, len(_CELL_FRACTIONS)) > R)
                & (R > 0)).reshape(len(_CELL_FRACTIONS), m)
        return good.any(axis=0)
    for frac in _CELL_FRACTIONS:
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
