r"""The one-parameter table route of the certified spectral radius: the table.

For a group of monic polynomials whose coefficients are an affine family
``c(b) = c0 + b r`` of one parameter ``b`` (fitted and checked cell by cell,
:func:`analysis.polyfamily._one_parameter_family`): a warm-start table over
the range of ``b`` (:func:`_dominant_table`: node roots by companion
eigenvalues and Aberth's iteration, :mod:`analysis.polyaberth`; interval
certificates of the number of roots outside a separating circle, by
Schur-Cohn up to core degree ``_DOM_MAX_DEGREE`` and by the argument
principle above it, :func:`_certify_intervals`), with the cubic warm-start
terms of its intervals (:func:`_hermite_terms`).  Above core degree
``_DOM_MAX_DEGREE`` a base interval where the dominant pair turns from real
to complex takes a certificate of the two roots outside a circle below the
pair instead of refinement (:mod:`analysis.polypair`).  The cells are solved
from the table in :mod:`analysis.polychunk` (Newton on the dominant root
only, accepted by its inclusion disc and the interval's certificate; the
rescue of the cells left).  The dispatcher is
:func:`analysis.polyradius._radius_of_coefficients`.

The route's modules: :mod:`analysis.polyfamily` (the family's fit),
this module (the table and its interval certificates),
:mod:`analysis.polyaberth` (the nodes' roots), :mod:`analysis.polypair` (the
pair intervals), :mod:`analysis.polychunk` (the cells).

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

from .polyaberth import _ABERTH_MIN_DEGREE, _family_roots, _roots_from_known
from .polystab import _U, _dominant_of_roots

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
#: ms a node; Aberth's iteration on the outer roots only
#: (:func:`analysis.polyaberth._aberth_outer`) a few hundredths.  README
#: path/human table (load 7, min of 40): (8, 1) 7.7-7.9 ms, 10 companion
#: rows; (16, 1) 6.6-6.7 ms, 7 (the other side decides 1 of the 3 rows that
#: do not converge from the nearest node); (32, 1) 9.3 ms, 13; (16, 4, 1)
#: 7.4-7.9 ms; with every root iterated (8, 1) was the fastest, (32, 8, 1)
#: slower (4 of 6 nodes 8 apart did not converge: 13.3-17 against 10.6-11.7
#: ms).
_STRIDES = (16, 1)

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
    # the pair intervals (analysis.polypair imports this module)
    from .polypair import _pair_of_roots, _pair_table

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
            dom = (*dom, _dominant_slope(fam, dom[0], uf, bf))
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
            # the pair's node data (fields 5-10, :func:`_pair_of_roots`) at
            # the ends of these rows only (the base nodes' roots: known_z[0])
            rows = np.flatnonzero(bad)
            ends = np.unique(np.concatenate([rows, rows + 1]))
            pdata = _pair_of_roots(fam, known_z[0][ends], un[ends], bn[ends])
            pair_arr = []
            for a in pdata:
                full = np.zeros(nb + 1, dtype=a.dtype)
                full[ends] = a
                pair_arr.append(np.stack([full[:-1], full[1:]], axis=1))
            pair = _pair_table(nb_arr, [*nd_arr, *pair_arr], rows, dict(fam, _h=h))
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
               refined=np.flatnonzero(levels > 0), off=off, good=good, k=k, R=Rs, lo=clo, hi=chi, zl=zl, dz=dz, rho2=r2,
               ha=ha, hc=hc, n_nodes=total + 1, pgood=None,
               kgood=np.where(good, k, 0).astype(np.int8))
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
