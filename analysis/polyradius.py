r"""Certified spectral radius of a batch of polynomials.

The two routes of :func:`analysis.spectral.loop_spectral_radius`'s
``"polynomial"`` method, on any batch of monic characteristic polynomials
(:func:`_radius_of_coefficients`), built on the kernels of
:mod:`analysis.polystab`:

* one-parameter families (``c(b) = c0 + b r``, checked) of core degree
  ``<= _DOM_MAX_DEGREE``: the **dominant-root route** (a warm-start table
  with Schur-Cohn interval certificates, Newton on the dominant root only);
* any other batch: the **all-roots route** (certified Newton on every root
  from exact roots on a coarse sub-grid).

Cells that do not certify fall back to eigenvalues (the caller's
``fallback``, by default companion eigenvalues) and are counted.
"""

from __future__ import annotations

import math

import numpy as np

from . import polyprofile as _prof
from .polydelay import _delay_line_radius, ring_starts, top_split
from .polystab import (
    _NEWTON_MAX_ITER,
    _p_and_dp,
    _RHO_TOL,
    _U,
    _certified_radius,
    _circle_count,
    _companion_roots,
    _disc_bound,
    _dominant_of_roots,
    _min_separation,
    _schur_cohn_count,
    _schur_cohn_point,
    _sparse_horner,
)

__all__ = []

#: Largest stacked-matrix chunk (bytes) before ``chunk_cells`` is capped.
_CHUNK_BYTES = 64 * 2**20

#: Coarse-grid stride of the warm start (every s-th point along each axis).
_COARSE_STRIDE = 8

#: Largest complex root array per chunk (bytes) in the polynomial path.
_ROOT_BYTES = 8 * 2**20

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

#: Base nodes of the table with companion roots (every ``_ANCHOR``-th; the
#: others and the refinement nodes by Aberth's iteration from the nearest
#: node's roots, :func:`_family_roots`).
_ANCHOR = 8

#: Refinement levels of a base interval whose certificate fails somewhere:
#: it is split into 2**level sub-intervals, level by level in this sequence.
_TABLE_LEVELS = (0, 2, 5)

#: Cells per chunk of the dominant-root route (the working set of one chunk,
#: ~20 complex arrays, stays in cache).
_DOM_CHUNK = 8192

#: Newton steps every cell takes before the first check; cells not yet
#: certified take up to ``_NEWTON_MAX_ITER`` in all.
_DOM_NEWTON = 2

#: The same above core degree ``_DOM_MAX_DEGREE``: the inclusion radius
#: ``nd |p/p'|`` asks for a smaller Newton step (measured on the 47-state
#: path/human map: after 2 steps 85% of the cells were not yet accepted,
#: after 4 under 1%).
_DOM_NEWTON_HIGH = 4


def _first_steps(nd):
    return _DOM_NEWTON if nd <= _DOM_MAX_DEGREE else _DOM_NEWTON_HIGH

#: Candidate separating radii, as fractions of the way from the largest
#: non-dominant root modulus to the dominant one (see _certify_intervals).
_SEP_FRACTIONS = (0.5, 0.3, 0.7, 0.15, 0.85, 0.4, 0.6)

#: Relative slack of a certified box in ``b`` beyond its interval.
_BOX_SLACK = 1e-12

#: Passes of the cluster stage (:func:`_cluster_stage`): each spreads the
#: decisions one cell further along the rows and columns.
_CLUSTER_PASSES = 64

#: Coefficients cached between the two passes below this size (bytes).
_CACHE_BYTES = 64 * 2**20


def _slices(n, chunk):
    return [slice(i, min(i + chunk, n)) for i in range(0, n, chunk)]


def _certify_intervals(bl, bh, dl, dh, fam):
    """Certificates of ``b``-intervals of a one-parameter family.

    Interval ``[bl, bh]`` (arrays), with the dominant data ``(z, k, rho1,
    rho2)`` of :func:`_dominant_of_roots` at both ends (``dl``, ``dh``).  A
    separating radius ``R`` between ``hi = max rho2`` and ``lo = min rho1``
    of the ends is certified (:func:`_schur_cohn_count` on ``p_b(R w)`` over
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
    # every candidate radius in one batched recursion; the first that holds
    todo = np.flatnonzero(sep)
    fr = np.asarray(_SEP_FRACTIONS)
    Rc = hi2[todo, None] + fr[None, :] * (lo1 - hi2)[todo, None]  # (t, c)
    nc = fr.size
    ok = _box_count_ok(np.repeat(bm[todo], nc), np.repeat(hw[todo], nc), Rc.ravel(),
                       np.repeat(kl[todo], nc), fam).reshape(todo.size, nc)
    first = np.argmax(ok, axis=1)
    good = np.zeros(bl.size, dtype=bool)
    good[todo] = ok.any(axis=1)
    Rs = np.ones(bl.size)
    Rs[todo] = Rc[np.arange(todo.size), first]
    return good, kl, Rs, bl - 0.5 * eta, bh + 0.5 * eta, hi2


def _box_count_ok(bm, hw, R, k, fam):
    """True where ``p_b(R w)``, ``|b - bm| <= hw``, has ``nd - k`` zeros inside.

    Schur-Cohn (:func:`_schur_cohn_count`) up to degree ``_DOM_MAX_DEGREE``;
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
    for j, e in enumerate(exps):
        e = int(e)
        pw = R ** e
        mid = c0[j] + bm * r[j]
        dev = hw * r[j]
        X0[e] = mid * pw
        X1[e] = dev * pw
        rad = (allow[j] + (4.0 * _U + fam.get("crel", 0.0))
               * (abs(c0[j]) + np.abs(bm * r[j]) + np.abs(dev))) * pw
        Rad[e] = (rad + (e + 4) * _U * (np.abs(X0[e]) + np.abs(X1[e]))) * (1.0 + 8.0 * _U)
    count, ok = _schur_cohn_count(X0, X1, Rad, nd)
    return ok & (count == nd - k)


def _winding_box_ok(bm, hw, R, k, fam):
    """:func:`_box_count_ok` by :func:`_circle_count` (any degree).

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
        for j, e in enumerate(exps):
            e = int(e)
            pw = R ** e
            mid = c0[j] + bm * r[j]
            a[:, e] = mid * pw
            wid = hw * abs(r[j])
            dev[:, e] = ((wid + allow[j] + g * (abs(c0[j]) + np.abs(bm * r[j]) + wid)) * pw
                         * (1.0 + 8.0 * _U) + (e + 4) * _U * np.abs(a[:, e]))
    return _winding_ok(a, dev, nd - k)


def _winding_ok(a, dev, want):
    """``_circle_count(a, dev) == want``, with more samples where unproved."""
    nd = a.shape[1] - 1
    K = max(_WINDING_K, 1 << int(math.ceil(math.log2(4 * (nd + 1)))))
    count, ok = _circle_count(a, dev, K)
    good = ok & (count == want)
    retry = np.flatnonzero(~ok)
    if retry.size:
        c2, ok2 = _circle_count(a[retry], dev[retry], 8 * K)
        good[retry] = ok2 & (c2 == np.asarray(want)[retry] if np.ndim(want) else c2 == want)
    return good


def _family_roots(fam, b, start=None):
    """Roots of the family's core polynomial at parameters ``b``: companion
    eigenvalues, or (``start``: the roots at a neighbouring parameter)
    :func:`_aberth` from them, with companion eigenvalues where it does not
    converge.  Warm starts and separating radii of the table only; nothing
    is concluded from them (the certificates are the counts)."""
    cvals = fam["c0"][None, :] + b[:, None] * fam["r"][None, :]
    if start is None or fam["nd"] < _ABERTH_MIN_DEGREE:
        return _companion_roots(cvals, fam["cols"], fam["nd"])
    z, conv = _aberth(cvals, fam["exps"], start)
    bad = np.flatnonzero(~conv)
    if bad.size:
        z[bad] = _companion_roots(cvals[bad], fam["cols"], fam["nd"])
    return z


#: Iterations of :func:`_aberth`, and its convergence test (relative step).
_ABERTH_ITER = 8
_ABERTH_TOL = 1e-13
_ABERTH_TOP = 3

#: Smallest degree that takes Aberth's iteration (below it the companion
#: eigenvalues of the small matrices are cheaper).
_ABERTH_MIN_DEGREE = 12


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
    eye = np.eye(nd, dtype=bool)
    with np.errstate(all="ignore"):
        for _ in range(_ABERTH_ITER):
            zl = z[live]
            p, dp = _p_and_dp(zl, cvals[live], exps)
            w = p / dp
            diff = zl[:, :, None] - zl[:, None, :]
            diff[:, eye] = np.inf
            s = (1.0 / diff).sum(axis=2)
            corr = w / (1.0 - w * s)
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
    nodes only), ``level`` in ``_TABLE_LEVELS``.  Exact companion eigenvalues at the nodes give
    the dominant root for the warm start; the certificates come from
    :func:`_certify_intervals`.
    """
    bs, blo, bhi = fam["b_scale"], fam["b_lo"], fam["b_hi"]
    u_lo, u_hi = math.asinh(blo / bs), math.asinh(bhi / bs)
    nb = _TABLE_BASE if u_hi > u_lo else 1
    h = (u_hi - u_lo) / nb if u_hi > u_lo else 1.0

    known_u, known_z = [], []  # every node's roots: starts for the next ones

    def nodes(un):
        bn = bs * np.sinh(un)
        bn[un <= u_lo] = blo
        bn[un >= u_hi] = bhi
        uf, bf = un.ravel(), bn.ravel()
        if not known_u:  # companion roots every _ANCHOR-th node, Aberth between
            anchor = np.zeros(uf.size, dtype=bool)
            anchor[::_ANCHOR] = True
            anchor[-1] = True
            roots = np.empty((uf.size, fam["nd"]), dtype=complex)
            roots[anchor] = _family_roots(fam, bf[anchor])
            ia = np.flatnonzero(anchor)
            near = ia[np.abs(uf[:, None] - uf[ia][None, :]).argmin(axis=1)]
            rest = np.flatnonzero(~anchor)
            if rest.size:
                roots[rest] = _family_roots(fam, bf[rest], roots[near[rest]])
        else:
            ku = np.concatenate(known_u)
            kz = np.concatenate(known_z)
            near = np.abs(uf[:, None] - ku[None, :]).argmin(axis=1)
            roots = _family_roots(fam, bf, kz[near])
        known_u.append(uf)
        known_z.append(roots)
        dom = _dominant_of_roots(roots)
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
        rounds.append((todo, q, (good, k, Rs, clo, chi, zl, zh - zl, r2)))
        bad = ~good.reshape(todo.size, q).all(axis=1)
        if step == len(_TABLE_LEVELS) - 1 or not bad.any():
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
    good, k, Rs, clo, chi, zl, dz, r2 = out
    return dict(u_lo=u_lo, h=h, nb=nb, levels=levels, scale=sizes.astype(float),
                off=off, good=good, k=k, R=Rs, lo=clo, hi=chi, zl=zl, dz=dz, rho2=r2,
                n_nodes=total + 1)


def _dominant_chunk(cs, b, fam, tab, tol=_RHO_TOL):
    r"""Certified spectral radius of a chunk of a one-parameter family.

    ``cs`` the coefficient columns of the chunk (floats where constant over
    the family), ``b`` (m,) the cells' parameter.  Each cell: warm start
    from the table (linear in ``u``), ``_DOM_NEWTON`` Newton steps on the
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
        z = tab["zl"].take(j) + w * tab["dz"].take(j)
        z, rho, e = _newton_dominant(z, cs, fam, _first_steps(fam["nd"]))
        ok = _interval_ok(cs, b, z, rho, e, j, fam, tab, tol)
    return rho, ok, z, e, j


def _newton_dominant(z, cs, fam, steps):
    """``steps`` Newton steps from ``z``; returns ``(z, |z|, e)`` (the disc
    radius of :func:`_disc_bound` at the final ``z``)."""
    exps = fam["exps"]
    # complex copies of the varying columns: complex-complex arithmetic is
    # ~2x faster in numpy than mixed complex-real
    csc = [c if isinstance(c, float) else c.astype(complex) for c in cs]
    for _ in range(steps):
        p, dp = _sparse_horner(z, csc, exps)
        z = z - p / dp
    p, dp = _sparse_horner(z, csc, exps)
    rho, e = _disc_bound(z, p, dp, cs, fam)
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
    root) and the interval conditions again; every converged cell still not
    accepted gets a certificate of its own (:func:`_cell_certificates`).
    Returns ``(rho, ok)``.
    """
    with np.errstate(all="ignore"):
        rho = np.abs(z)
        ok = np.zeros(z.size, dtype=bool)
        slow = np.flatnonzero(~(2.0 * e <= tol * np.maximum(1.0, rho)))
        if slow.size:
            e = e.copy()
            csl = [c if isinstance(c, float) else c[slow] for c in cs]
            zs, rho[slow], e[slow] = _newton_dominant(
                z[slow], csl, fam, _NEWTON_MAX_ITER - _first_steps(fam["nd"]))
            z = z.copy()
            z[slow] = zs
            ok[slow] = _interval_ok(csl, b[slow], zs, rho[slow], e[slow], j[slow], fam,
                                    tab, tol)
        conv = 2.0 * e <= tol * np.maximum(1.0, rho)
        idx = np.flatnonzero(conv & ~ok)
        if idx.size:
            k = np.where(np.abs(z.imag) > e, 2, 1)
            ok[idx] = _cell_certificates([c if isinstance(c, float) else c[idx] for c in cs],
                                         rho[idx], e[idx], k[idx],
                                         tab["rho2"].take(j[idx]), fam)
    return rho, ok


def _cell_certificates(cs, rho, e, k, rho2, fam):
    """Per-cell certificate: exactly ``k`` roots outside ``|z| = R``.

    ``R`` between the next radius of the table (``rho2``) and the disc's
    inner edge ``rho - e``; :func:`_schur_cohn_point` on the cell's own
    polynomial, two radii tried.  True where it holds (see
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
        count, okc = _schur_cohn_point(X0, Rad, nd)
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
    cmin = np.array([co[:, j].min() for j in range(co.shape[1])])
    cmax = np.array([co[:, j].max() for j in range(co.shape[1])])
    if _prof._REC is not None:  # two reductions per column
        _prof.work("r", 2 * co.size, 2 * co.shape[1])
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


def _undecided(cv, cols, nd, defer):
    """Radius of cells no certificate decided: companion eigenvalues, or nan
    when ``defer`` (the caller's ``fallback`` overwrites them in
    :func:`_finish`, so the companion solve would be thrown away)."""
    if defer:
        return np.full(cv.shape[0], np.nan)
    return np.max(np.abs(_companion_roots(cv, cols, nd)), axis=1)


def _finish(rho, shape, fb, fallback):
    """``(rho, n_fallback)``: the cells in ``fb`` (lists of flat positions,
    companion eigenvalues so far) recomputed by ``fallback(positions)`` when
    given (the eigenvalues of the model's own matrices: companion matrices of
    badly scaled coefficients, such as the long human delay lines' 1e-30,
    lose digits)."""
    pos = np.concatenate(fb) if fb else np.zeros(0, dtype=np.int64)
    if pos.size and fallback is not None:
        with _prof.stage("fallback eigenvalues", pos.size):
            rho[pos] = fallback(pos)
    return rho.reshape(shape), int(pos.size)


def _radius_of_coefficients(compute, shape, chunk_cells, progress=None, coef_rel=None,
                            fallback=None):
    """Worker of :func:`_radius_polynomial` on any batch of polynomials.

    ``compute(ix)`` returns the monic coefficients (highest power first,
    shape ``(m, n + 1)``) of the cells ``ix`` (a slice or an integer array
    into the flattened ``shape``); it is called chunk by chunk.
    ``coef_rel()``, if given, returns a bound on the relative error of every
    coefficient computed so far (called after the first pass); it widens
    every certificate's rounding allowance.  ``fallback(positions)``, if
    given, returns the spectral radius of the cells at those flat positions
    that no certificate decided (default: companion eigenvalues).
    """
    size = int(np.prod(shape))
    slices = _slices(size, chunk_cells)
    stats, cache, first, nbytes = None, [], None, 0
    for sl in slices:
        co = compute(sl)
        with _prof.stage("column stats", co.shape[0]):
            stats = _column_stats(stats, co)
        if first is None:
            first = co
        nbytes += co.nbytes
        if cache is not None:
            cache.append(co)
            if nbytes > _CACHE_BYTES:
                cache = None
    nz = (stats["min"] != 0) | (stats["max"] != 0)
    nd = int(np.flatnonzero(nz).max())
    cols = np.flatnonzero(nz[: nd + 1])
    exps = nd - cols
    if nd == 0:
        if progress is not None:
            progress(size)
        return np.zeros(shape), 0, "zero"

    def chunk(i):
        if cache is not None:
            return cache[i]
        if i == 0:
            return first
        return compute(slices[i])

    def chunks():
        for i, sl in enumerate(slices):
            yield sl, chunk(i)

    crel = float(coef_rel()) if coef_rel is not None else 0.0
    with _prof.stage("column stats"):
        fam = _one_parameter_family(stats, cols, nd, chunk)
        fam["crel"] = crel
        # the fit is checked cell by cell anyway; here it picks the route (on
        # the cached chunks, or the first one)
        fits = fam is not None and all(_fits_family(c[:, cols], fam)
                                       for c in (cache if cache is not None else [first]))
    if not fits:
        if nd > _DOM_MAX_DEGREE:
            const = stats["min"][cols] == stats["max"][cols]
            rho, fb = _radius_nodes(compute, shape, chunks(), nd, cols, exps,
                                    chunk_cells, progress, crel, const,
                                    defer=fallback is not None)
            route = "delay line" if len(shape) >= 2 and top_split(exps, nd) else "nodes"
            return (*_finish(rho, shape, fb, fallback), route)
        rho, fb = _radius_allroots(compute, shape, chunks(), nd, cols, exps,
                                   chunk_cells, progress, crel,
                                   defer=fallback is not None)
        return (*_finish(rho, shape, fb, fallback), "all roots")
    with _prof.stage("table") as st:  # its cells: the table's nodes
        tab = _dominant_table(fam)
        st.add_cells(tab["n_nodes"])
    rho = np.empty(size)
    pending = []  # (positions, coefficient rows, z, j) of cells not yet accepted
    for sl, co in chunks():
        cvals = co[:, cols]
        for sub in _slices(cvals.shape[0], _DOM_CHUNK):
            cv = cvals[sub]
            with _prof.stage("dominant chunks", cv.shape[0]):
                cs = _columns(cv, fam)
                b = cs[fam["piv"]] if fam["piv"] is not None else np.zeros(cv.shape[0])
                r, ok, z, e, j = _dominant_chunk(cs, b, fam, tab)
            rho[sl.start + sub.start: sl.start + sub.stop] = r
            bad = np.flatnonzero(~ok)
            if bad.size:
                pending.append((sl.start + sub.start + bad, cv[bad], z[bad], e[bad],
                                j[bad]))
        if progress is not None:
            progress(sl.stop - sl.start)
    fb = []
    if pending:
        pos, cv_all, z_all, e_all, j_all = (np.concatenate(a) for a in zip(*pending))
        for sub in _slices(pos.size, _DOM_CHUNK):
            cv = cv_all[sub]
            with _prof.stage("rescue", cv.shape[0]):
                cs = _columns(cv, fam)
                b = cs[fam["piv"]] if fam["piv"] is not None else np.zeros(cv.shape[0])
                r, ok = _dominant_rescue(cs, b, z_all[sub], e_all[sub], j_all[sub], fam,
                                         tab)
            bad = np.flatnonzero(~ok)
            if bad.size:  # near a double root: both roots of the pair, one count
                from .polycluster import _cluster_radius, pair_starts

                with _prof.stage("pair cluster", bad.size):
                    rb, _, okb = _cluster_radius(np.ascontiguousarray(cv[bad]), exps, nd,
                                                 crel, pair_starts(z_all[sub][bad]))
                r[bad[okb]] = rb[okb]
                bad = bad[~okb]
            if bad.size:
                fb.append(pos[sub][bad])
                r[bad] = _undecided(cv[bad], cols, nd, fallback is not None)
            rho[pos[sub]] = r
    return (*_finish(rho, shape, fb, fallback), "dominant")


def _radius_allroots(compute, shape, chunks, nd, cols, exps, chunk_cells, progress,
                     crel=0.0, defer=False):
    """Certified Newton on all roots (:func:`_certified_radius`).

    Warm start: exact roots (companion eigenvalues) on a coarse sub-grid,
    every ``_COARSE_STRIDE``-th point along each axis of ``shape``; every
    point starts from its nearest coarse point.  Points that do not certify
    fall back to companion eigenvalues.  Returns ``(rho, n_fallback)``.
    """
    size = int(np.prod(shape))
    rho = np.empty(size)
    s = _COARSE_STRIDE
    cpos = [np.arange(0, L, s) for L in shape]
    cshape = tuple(c.size for c in cpos)
    if shape:
        cflat = np.ravel_multi_index(np.meshgrid(*cpos, indexing="ij"), shape).reshape(-1)
    else:
        cflat = np.zeros(1, dtype=np.int64)
    ncoarse = int(np.prod(cshape))
    croots = np.empty((ncoarse, nd), dtype=complex)
    csep = np.empty(ncoarse)
    cchunk = max(1, min(chunk_cells, _CHUNK_BYTES // (8 * 3 * nd * nd)))
    for sl in _slices(ncoarse, cchunk):
        co = compute(cflat[sl])
        croots[sl] = _companion_roots(co[:, cols], cols, nd)
        csep[sl] = _min_separation(croots[sl])
    chunk = max(1, min(chunk_cells, _ROOT_BYTES // (16 * nd)))
    fb = []
    for osl, co_all in chunks:
        for isl in _slices(osl.stop - osl.start, chunk):
            sl = slice(osl.start + isl.start, osl.start + isl.stop)
            cvals = co_all[isl][:, cols]
            m = sl.stop - sl.start
            if shape:
                idx = np.unravel_index(np.arange(sl.start, sl.stop), shape)
                cidx = tuple(np.minimum((i + s // 2) // s, c - 1)
                             for i, c in zip(idx, cshape))
                ci = np.ravel_multi_index(cidx, cshape)
            else:
                ci = np.zeros(m, dtype=int)
            r, ok = _certified_radius(cvals, exps, nd, croots[ci], csep[ci], crel=crel)
            bad = ~ok
            if np.any(bad):
                fb.append(sl.start + np.flatnonzero(bad))
                r[bad] = _undecided(cvals[bad], cols, nd, defer)
            rho[sl] = r
        if progress is not None:
            progress(osl.stop - osl.start)
    return rho, fb


def _coarse_nodes(shape, s):
    """Flat indices of the coarse sub-grid (every ``s``-th point per axis),
    its shape, and a function mapping flat cell positions to the nearest node."""
    cpos = [np.arange(0, L, s) for L in shape]
    cshape = tuple(c.size for c in cpos)
    if shape:
        cflat = np.ravel_multi_index(np.meshgrid(*cpos, indexing="ij"), shape).reshape(-1)
    else:
        cflat = np.zeros(1, dtype=np.int64)

    def nearest_of(pos):
        if not shape:
            return np.zeros(np.size(pos), dtype=np.int64)
        idx = np.unravel_index(pos, shape)
        cidx = tuple(np.minimum((i + s // 2) // s, c - 1) for i, c in zip(idx, cshape))
        return np.ravel_multi_index(cidx, cshape)

    def nearest(start, stop):
        return nearest_of(np.arange(start, stop))

    return cflat, cshape, nearest, nearest_of


def _node_certificates(cv, exps, nd, k, rho1, rho2, crel):
    r"""Separating circles of the nodes of :func:`_radius_nodes`.

    For each node polynomial (``cv`` its nonzero coefficients at descending
    ``exps``) with dominant data ``(k, rho1, rho2)``, the radius ``R = rho2
    + f (rho1 - rho2)``, ``f`` in ``(0.5, 0.3, 0.7)``, is kept when the
    argument principle (:func:`analysis.polystab._circle_count`, with the
    rounding allowance of the coefficients) proves exactly ``nd - k`` zeros
    inside; ``L`` is then a lower bound of ``|p|`` on the circle (the
    smallest sample modulus less the same ``delta``).  Returns ``(R, L,
    ok)``.
    """
    m = cv.shape[0]
    K = max(_WINDING_K, 1 << int(math.ceil(math.log2(4 * (nd + 1)))))
    Rs, Ls = np.ones(m), np.zeros(m)
    ok = np.zeros(m, dtype=bool)
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    sep = (rho1 > rho2 * (1.0 + 1e-9)) & (rho1 > 0) & np.isfinite(rho1)
    j = np.arange(nd + 1)
    for f in (0.5, 0.3, 0.7):
        todo = np.flatnonzero(sep & ~ok)
        if not todo.size:
            break
        R = rho2[todo] + f * (rho1[todo] - rho2[todo])
        a = np.zeros((todo.size, nd + 1))
        with np.errstate(all="ignore"):
            for col, e in enumerate(exps):
                e = int(e)
                a[:, e] = cv[todo, col] * R ** e
            dev = (g + (j + 4) * _U) * np.abs(a) * (1.0 + 8.0 * _U)
            count, okc = _circle_count(a, dev, K)
            A = np.abs(a)
            delta = ((2.0 * np.pi / K) * ((A + dev) @ np.minimum(j, nd - j))
                     + dev.sum(axis=1)
                     + 10.0 * math.log2(K) * math.sqrt(K) * _U * A.sum(axis=1))
            vmin = np.abs(np.fft.fft(a, n=K, axis=1)).min(axis=1)
        # L: |p| on the circle >= the nearest sample's modulus less the
        # change over half a sample spacing (delta uses a whole one) and the
        # rounding; in units of the unscaled polynomial at radius R
        L = vmin - delta
        good = okc & (count == nd - k[todo]) & (L > 0)
        again = np.flatnonzero(~okc)
        if again.size:  # 8 times the samples where the circle was too coarse
            K8 = 8 * K
            with np.errstate(all="ignore"):
                c8, ok8 = _circle_count(a[again], dev[again], K8)
                d8 = ((2.0 * np.pi / K8) * ((A[again] + dev[again]) @ np.minimum(j, nd - j))
                      + dev[again].sum(axis=1)
                      + 10.0 * math.log2(K8) * math.sqrt(K8) * _U * A[again].sum(axis=1))
                v8 = np.abs(np.fft.fft(a[again], n=K8, axis=1)).min(axis=1)
            L[again] = v8 - d8
            good[again] = ok8 & (c8 == nd - k[todo][again]) & (L[again] > 0)
        sel = todo[good]
        Rs[sel], Ls[sel], ok[sel] = R[good], L[good], True
    return Rs, Ls, ok


def _radius_nodes(compute, shape, chunks, nd, cols, exps, chunk_cells, progress,
                  crel, const, defer=False):
    r"""Certified dominant root of any group: Newton from nodes, Rouche to them.

    Nodes: the coarse sub-grid of ``shape`` (every ``_COARSE_STRIDE``-th
    point per axis) with their dominant root from the cluster certificate
    (grids whose polynomial is a long delay line, :func:`_nodes_by_cluster`)
    or from exact companion roots, each with a separating
    circle ``|z| = R`` outside which exactly ``k`` roots lie and a lower
    bound ``L`` of ``|p_node|`` on it (:func:`_node_certificates`).  A cell
    takes its nearest node's dominant root as warm start and Newton steps on
    that root only (:func:`_newton_dominant`); its polynomial differs from
    the node's by ``Delta``, with ``|Delta(z)| <= sum_j (|c_j - c_j^node| +
    gamma |c_j|) R^{e_j}`` on the circle.  When that is below ``L``,
    Rouche's theorem gives the cell exactly ``k`` roots outside the circle;
    with its Newton inclusion disc(s) outside it (and the mirror disc
    disjoint for ``k = 2``), those discs hold them, so ``|rho - |z|| <= e``
    (accepted when ``2 e <= 1e-9 max(1, rho)``).  Cells still undecided:
    the all-roots certificate from the node's roots, then (grids only) the
    cluster stage (:func:`_cluster_stage`: warm starts from the grid
    neighbours and the node's outermost roots, certified by inclusion discs
    and one circle count); the rest fall back to companion eigenvalues (or
    the caller's fallback).  ``const[j]``: column ``j`` is the same in every
    cell.  Returns ``(rho, n_fallback)``.
    """
    size = int(np.prod(shape))
    rho = np.empty(size)
    grid = len(shape) >= 2  # a grid (a Monte Carlo batch has no neighbours)
    zdom = np.full(size if grid else 0, np.nan + 0j)  # certified dominant roots
    # grids of long delay lines: every cell first by Rouche against its own
    # top part (analysis.polydelay); the nodes below serve the cells left
    left_pos, left_cv = None, None
    if grid and top_split(exps, nd) is not None:
        lp, lc = [], []
        for osl, co_all in chunks:
            cv_all = co_all[:, cols]
            for isl in _slices(osl.stop - osl.start, _DOM_CHUNK):
                cv = np.ascontiguousarray(cv_all[isl])
                with _prof.stage("first pass", cv.shape[0]):
                    r, z, ok = _delay_line_radius(cv, exps, nd, crel)[:3]
                p0 = osl.start + isl.start
                rho[p0: p0 + cv.shape[0]] = r
                zdom[p0 + np.flatnonzero(ok)] = z[ok]
                bad = np.flatnonzero(~ok)
                lp.append(p0 + bad)
                lc.append(cv[bad])
            if progress is not None:
                progress(osl.stop - osl.start)
        left_pos = np.concatenate(lp)
        left_cv = np.concatenate(lc) if lc else np.zeros((0, cols.size))
        progress = None  # every cell reported
        if left_pos.size and len(exps) == top_split(exps, nd)[0] + 2 and exps[-1] == 0:
            # z^e T + b: the cluster stage with the delay ring's branches as
            # warm starts (no nodes); the nodes below for what it leaves
            rho[left_pos] = np.nan
            with _prof.stage("ring starts", left_pos.size):
                rs = ring_starts(left_cv, exps, nd)
            left = _cluster_stage(compute, shape, left_pos,
                                  np.full(left_pos.size, np.nan + 0j), rs, nd, cols, exps,
                                  crel, rho, zdom)
            keep = np.isin(left_pos, left)
            left_pos, left_cv = left_pos[keep], left_cv[keep]
        if not left_pos.size:
            return rho, []
    nodes_stage = _prof.stage("nodes", size if left_pos is None else left_pos.size)
    nodes_stage.__enter__()  # (no return before its __exit__ below)
    # small batches (a Monte Carlo delay group): denser nodes, since an
    # undecided cell costs more than a node
    stride = max(2, min(_COARSE_STRIDE, int(math.sqrt(max(size, 1)) / 6)))
    cflat, cshape, nearest, nearest_of = _coarse_nodes(shape, stride)
    nn = cflat.size
    # the nodes needed: all, or the nearest of the cells the first pass left
    used = np.arange(nn) if left_pos is None else np.unique(nearest_of(left_pos))
    cvn = np.full((nn, cols.size), np.nan)
    zn = np.full(nn, np.nan + 0j)
    kn = np.zeros(nn, dtype=np.int64)
    r1 = np.full(nn, np.nan)
    r2 = np.full(nn, np.nan)
    cchunk = max(1, min(chunk_cells, _CHUNK_BYTES // (8 * 3 * nd * nd)))
    croots = np.full((nn, nd), np.nan + 0j)
    for sl in _slices(used.size, cchunk):
        cvn[used[sl]] = compute(cflat[used[sl]])[:, cols]
    if grid:
        sub = [a[used] for a in (zn, kn, r1, r2)]
        need = used[_nodes_by_cluster(cvn[used], exps, nd, crel, *sub)]
        zn[used], kn[used], r1[used], r2[used] = sub
    else:
        need = used
    croots[:, 0] = zn  # the nodes decided above: their dominant root (a warm start)
    for sl in _slices(need.size, cchunk):  # the other nodes: companion roots
        ix = need[sl]
        croots[ix] = _companion_roots(cvn[ix], cols, nd)
        zn[ix], kn[ix], r1[ix], r2[ix] = _dominant_of_roots(croots[ix])
    csep = None  # the all-roots certificates' separations, when first needed
    Rn, Ln, okn = np.ones(nn), np.zeros(nn), np.zeros(nn, dtype=bool)
    Rn[used], Ln[used], okn[used] = _node_certificates(cvn[used], exps, nd, kn[used],
                                                       r1[used], r2[used], crel)
    fam = dict(exps=exps, nd=nd, crel=crel)
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    tol = _RHO_TOL
    fb = []

    def accept(cs, ci, z, r, e, nodes=None):
        cvn_, kn_, Rn_, Ln_, okn_ = nodes if nodes is not None else (cvn, kn, Rn, Ln, okn)
        R = Rn_[ci]
        S = np.zeros(ci.size)
        for col, ex in enumerate(exps):
            c = cs[col]
            d = np.abs(c - cvn_[ci, col]) + g * np.abs(c)
            S += d * R ** int(ex)
        kk = np.where(np.abs(z.imag) > e, 2, 1)
        return ((2.0 * e <= tol * np.maximum(1.0, r)) & okn_[ci] & (kk == kn_[ci])
                & (S * (1.0 + 64.0 * _U) < Ln_[ci]) & (r - e > R))

    def blocks():  # (flat positions, coefficient rows) of the cells to do
        if left_pos is not None:
            for sub in _slices(left_pos.size, _DOM_CHUNK):
                yield left_pos[sub], left_cv[sub], None
            return
        for osl, co_all in chunks:
            cv_all = co_all[:, cols]
            for isl in _slices(osl.stop - osl.start, _DOM_CHUNK):
                yield (np.arange(osl.start + isl.start, osl.start + isl.stop),
                       cv_all[isl], None)
            yield None, None, osl.stop - osl.start

    pend = []  # (positions, own Newton iterates) left for the cluster stage
    for pos_b, cv, done in blocks():
        if pos_b is None:
            if progress is not None:
                progress(done)
            continue
        cs = [float(cv[0, c]) if const[c] else np.ascontiguousarray(cv[:, c])
              for c in range(cols.size)]
        ci = nearest_of(pos_b)
        with np.errstate(all="ignore"):
            z, r, e = _newton_dominant(zn[ci], cs, fam, _first_steps(nd))
            ok = accept(cs, ci, z, r, e)
            bad = np.flatnonzero(~ok)
            if bad.size:  # more Newton steps, then the check again
                csb = [c if isinstance(c, float) else c[bad] for c in cs]
                zb, rb, eb = _newton_dominant(z[bad], csb, fam,
                                              _NEWTON_MAX_ITER - _first_steps(nd))
                okb = accept(csb, ci[bad], zb, rb, eb)
                r[bad] = rb
                z[bad] = zb
                ok[bad] = okb
        if grid:
            zdom[pos_b[ok]] = z[ok]
        bad = np.flatnonzero(~ok)
        if bad.size and not grid:  # second chance: every root, from the node's roots
            if csep is None:
                csep = _min_separation(croots)
            rb, okb = _certified_radius(cv[bad], exps, nd, croots[ci[bad]],
                                        csep[ci[bad]], crel=crel)
            r[bad] = rb
            bad = bad[~okb]
        if bad.size and grid:
            pend.append((pos_b[bad], z[bad]))
            r[bad] = np.nan
        elif bad.size:
            fb.append(pos_b[bad])
            r[bad] = _undecided(cv[bad], cols, nd, defer)
        rho[pos_b] = r
    nodes_stage.__exit__(None, None, None)
    if pend:
        pos = np.concatenate([p for p, _ in pend])
        zown = np.concatenate([z for _, z in pend])
        left = _cluster_stage(compute, shape, pos, zown, croots[nearest_of(pos)], nd,
                              cols, exps, crel, rho, zdom)
        ci = np.unique(nearest_of(left))
        ci = ci[np.isnan(croots[ci, 1])]  # nodes decided without their roots
        if ci.size:  # their companion roots: more warm starts, once more
            croots[ci] = _companion_roots(cvn[ci], cols, nd)
            left = _cluster_stage(compute, shape, left, np.full(left.size, np.nan + 0j),
                                  croots[nearest_of(left)], nd, cols, exps, crel, rho,
                                  zdom)
        if left.size:
            cvl = np.ascontiguousarray(compute(left)[:, cols])
            rho[left] = _undecided(cvl, cols, nd, defer)
            fb.append(left)
    return rho, fb


def _nodes_by_cluster(cvn, exps, nd, crel, zn, kn, r1, r2):
    """Dominant data of grid nodes without companion roots, where it certifies.

    A node whose polynomial has a top part (:func:`analysis.polycluster.top_starts`,
    a long delay line) takes Newton from that part's roots and the cluster
    certificate (:func:`analysis.polycluster._cluster_radius`); where it
    proves exactly the dominant root's ``k`` roots outside its circle ``R``,
    ``zn``, ``kn`` and ``r1`` are set and ``r2 = 2 R - r1`` (so that
    :func:`_node_certificates`' first separating radius, half way, is ``R``;
    it counts again there and bounds ``|p|`` on it).  Writes those nodes'
    entries; returns the indices of the others (companion roots).
    """
    from .polycluster import _cluster_radius, top_starts

    st = top_starts(cvn, exps, nd)
    if not st.shape[1]:
        return np.arange(cvn.shape[0])
    _, z, ok, R, q = _cluster_radius(cvn, exps, nd, crel, st, details=True)
    with np.errstate(invalid="ignore"):
        real = np.abs(z.imag) <= 1e-10 * np.abs(z)
    k = np.where(real, 1, 2)
    ok &= q == k
    sel = np.flatnonzero(ok)
    zn[sel] = np.where(real[sel], z[sel].real + 0j, z[sel])
    kn[sel] = k[sel]
    r1[sel] = np.abs(z[sel])
    r2[sel] = 2.0 * R[sel] - r1[sel]
    return np.flatnonzero(~ok)


def _cluster_stage(compute, shape, pos, zown, roots, nd, cols, exps, crel, rho, zdom):
    """The cluster stage (:mod:`analysis.polycluster`) for the grid cells at
    flat positions ``pos`` that the nodes left undecided.

    Warm starts: the certified dominant roots of the four grid neighbours
    (``zdom``), the cell's own Newton iterate ``zown``, the roots of the
    top part of its polynomial (:func:`analysis.polycluster.top_starts`) and the
    :data:`analysis.polycluster.NODE_STARTS` outermost roots of its nearest
    node (``roots``).  Cells still undecided are retried while a neighbour
    of theirs was newly decided (the decisions spread along the rows and
    columns), at most ``_CLUSTER_PASSES`` times.  Writes ``rho`` and
    ``zdom``; returns the positions still undecided.
    """
    with _prof.stage("cluster stage", pos.size):
        return _cluster_stage_body(compute, shape, pos, zown, roots, nd, cols, exps, crel,
                                   rho, zdom)


def _cluster_stage_body(compute, shape, pos, zown, roots, nd, cols, exps, crel, rho, zdom):
    from .polycluster import _cluster_radius, grid_neighbours, node_starts, top_starts

    cv = np.ascontiguousarray(compute(pos)[:, cols])
    base = np.concatenate([zown[:, None], top_starts(cv, exps, nd), node_starts(roots)],
                          axis=1)
    remaining = np.ones(pos.size, dtype=bool)
    todo = np.arange(pos.size)
    for it in range(_CLUSTER_PASSES):
        nb = grid_neighbours(zdom, shape, pos[todo])
        starts = np.concatenate([nb, base[todo]], axis=1) if it == 0 else nb
        r, z, ok = _cluster_radius(cv[todo], exps, nd, crel, starts)
        sel = todo[ok]
        rho[pos[sel]] = r[ok]
        zdom[pos[sel]] = z[ok]
        remaining[sel] = False
        if not sel.size or not remaining.any():
            break
        # next pass: the undecided cells next to a newly decided one
        fresh = np.full(zdom.size, np.nan + 0j)
        fresh[pos[sel]] = 1.0
        todo = np.flatnonzero(remaining)
        todo = todo[np.isfinite(grid_neighbours(fresh, shape, pos[todo])).any(axis=1)]
        if not todo.size:
            break
    done = np.isfinite(zdom[pos])
    return pos[~done]
