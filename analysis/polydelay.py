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
close to ``T``'s root) are left to the nodes and the cluster stage, whose
circle count (:func:`analysis.polycluster._count_inside`) tries
:func:`_rouche_top_count` first.

References: P. Henrici, Applied and Computational Complex Analysis I
(1974), Thm. 4.10b (Rouche) and 6.4e (inclusion discs).
"""

from __future__ import annotations

import numpy as np

from . import polyprofile as _prof
from .polystab import _RHO_TOL, _U, _companion_roots, _p_and_dp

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

#: Newton steps of the first pass on every cell (from ``T``'s root the
#: dominant root's error falls as ``d^(2^k)``, ``d`` ~ the tail's
#: perturbation); the cells whose disc is still wide take more.
_FIRST_STEPS = 3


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


def _top_roots(tc, dT):
    """All roots (m, dT) of the monic top parts ``tc`` (m, dT + 1) (every
    coefficient, descending): closed form for ``dT <= 2`` (the smaller real
    root of a quadratic from the product, no cancellation), else companion
    eigenvalues.  Approximations only: :func:`_top_discs` certifies."""
    m = tc.shape[0]
    with np.errstate(all="ignore"):
        if dT == 1:
            return (-tc[:, 1] + 0j)[:, None]
        if dT == 2:
            b, c = tc[:, 1], tc[:, 2]
            disc = b * b - 4.0 * c
            out = np.empty((m, 2), dtype=complex)
            re = disc >= 0
            s = np.sqrt(np.where(re, disc, 0.0))
            q = -0.5 * (b + np.where(b >= 0, s, -s))
            r1 = q
            r2 = np.where(q != 0, c / np.where(q != 0, q, 1.0), 0.0)
            out[:, 0] = np.where(re, r1, -0.5 * b + 0.5j * np.sqrt(np.where(re, 0.0, -disc)))
            out[:, 1] = np.where(re, r2, np.conj(out[:, 0]))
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
    d[~np.isfinite(d)] = np.inf
    ok = np.all(np.isfinite(d), axis=1)
    for i in range(dT):
        for j in range(i):
            ok &= np.abs(r[:, i] - r[:, j]) > (d[:, i] + d[:, j]) * (1.0 + 1e-12)
    if _prof._REC is not None:
        pairs = dT * (dT - 1) // 2
        _prof.work("r", d.size * 3 + 4 * pairs * d.shape[0], 3 + 4 * pairs)
        _prof.work("f", pairs * d.shape[0], pairs)
    return d, ok


def _top_discs(tc, dT, r):
    """Newton inclusion radii ``delta`` (m, dT) of the roots ``r`` of the
    centre polynomials ``tc`` (exact doubles; Horner rounding ``10 (dT + 1)
    eps`` allowed for), and ``ok`` (m,): the ``dT`` discs pairwise disjoint
    (so each holds exactly one root) and finite."""
    exps = np.arange(dT, -1, -1)
    with np.errstate(all="ignore"):
        p, dp = _p_and_dp(r, tc, exps)
        ar = np.abs(r)
        S, dS = _p_and_dp(ar + 0j, np.abs(tc), exps)
        g = 10.0 * (dT + 1) * np.finfo(float).eps
        den = np.abs(dp) - g * dS.real
        d = dT * (np.abs(p) + g * S.real) / np.where(den > 0, den, np.nan) * (1.0 + 16.0 * _U)
    if _prof._REC is not None:
        _prof.work("f", 3 * r.size, 3)
        _prof.work("r", 10 * r.size, 10)
    return _disjoint(r, d, dT)


def _parts(cv, exps, nd, crel, split):
    """Top coefficients (all ``dT + 1``), their box half-widths, and the
    tail's ``(|b_j| + dev_j)`` with its exponents."""
    i, e, dT = split
    m = cv.shape[0]
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    tc = np.zeros((m, dT + 1))
    for col in range(i + 1):
        tc[:, int(nd - exps[col])] = cv[:, col]
    tdev = g * np.abs(tc)
    tdev[:, 0] = 0.0  # monic: the leading 1 is exact
    tail = np.abs(cv[:, i + 1:]) * (1.0 + g)
    if _prof._REC is not None:
        _prof.work("r", m * (3 * (dT + 1) + 2 * (cv.shape[1] - i - 1)), 4)
    return tc, tdev, tail, np.asarray(exps[i + 1:], dtype=np.int64)


def _margin(R, e, r, d, tdev, tail, texps):
    """``(ok, n_in)`` of the Rouche inequality on ``|z| = R`` (module
    docstring); ``R`` (m,), ``r``/``d`` (m, dT) the top roots and discs."""
    with np.errstate(all="ignore"):
        gap = np.abs(R[:, None] - np.abs(r)) - d
        lt = np.prod(gap, axis=1)
        dT = r.shape[1]
        pw = R[:, None] ** np.arange(dT, -1, -1)[None, :]
        lt = lt - (tdev * pw).sum(axis=1)
        bs = (tail * R[:, None] ** texps[None, :]).sum(axis=1)
        ok = (np.all(gap > 0, axis=1) & (lt > 0) & np.isfinite(bs)
              & (bs * (1.0 + _SLACK) < R ** e * lt * (1.0 - _SLACK)) & (R > 0))
        n_in = np.sum(np.abs(r) + d < R[:, None], axis=1)
    if _prof._REC is not None:
        m = R.size
        _prof.work("r", m * (7 * dT + 3 * (dT + 1) + 3 * texps.size + 12),
                   7 + 3 + 3 + 12)
        _prof.work("f", m * 2 * dT, 2)
    return ok, n_in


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
    okm, n_in = _margin(np.asarray(R, dtype=float), split[1], r, d, tdev, tail, texps)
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


def _delay_line_radius(cv, exps, nd, crel, tol=_RHO_TOL):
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
    where not accepted).
    """
    from .polycluster import _polish

    m = cv.shape[0]
    rho = np.full(m, np.nan)
    zt = np.full(m, np.nan + 0j)
    ok = np.zeros(m, dtype=bool)
    Rout = np.full(m, np.nan)
    qout = np.zeros(m, dtype=np.int64)
    split = top_split(exps, nd)
    if split is None or m == 0:
        return rho, zt, ok, Rout, qout
    _, e, dT = split
    tc, tdev, tail, texps = _parts(cv, exps, nd, crel, split)
    r = _top_roots(tc, dT)
    d, okd = _top_discs(tc, dT, r)
    with np.errstate(all="ignore"):
        ar = np.abs(r)
        order = np.argsort(-np.where(np.isfinite(ar), ar, -np.inf), axis=1)
        r = np.take_along_axis(r, order, axis=1)
        d = np.take_along_axis(d, order, axis=1)
        ar = np.take_along_axis(ar, order, axis=1)
        # outer group: the largest root and, if complex, its conjugate
        cplx = np.abs(r[:, 0].imag) > d[:, 0]
        q = np.where(cplx, 2, 1)
        if dT == 1:
            nxt = np.zeros(m)
        else:
            rows = np.arange(m)
            nxt_i = np.minimum(q, dT - 1)
            nxt = np.where(q < dT, ar[rows, nxt_i] + d[rows, nxt_i], 0.0)
        z0 = np.where(r[:, 0].imag < 0, r[:, 0].conj(), r[:, 0])
        # Newton from T's root: a few steps on every row, then _polish (to
        # convergence) on the rows whose disc is not yet tight
        z = z0[:, None].copy()
        for _ in range(_FIRST_STEPS):
            p, dp = _p_and_dp(z, cv, exps)
            z = z - p / dp
        p, dp = _p_and_dp(z, cv, exps)
        S, dS = _p_and_dp(np.abs(z), np.abs(cv), exps)
        gam = 10.0 * (nd + 1) * np.finfo(float).eps + crel
        den = np.abs(dp) - gam * dS
        ez = nd * (np.abs(p) + gam * S) / np.where(den > 0, den, np.nan) * (1.0 + 16.0 * _U)
        ez[~np.isfinite(ez) | ~np.isfinite(z)] = np.inf
        z, ez = z[:, 0], ez[:, 0]
        z = np.where(z.imag < 0, z.conj(), z)
        if _prof._REC is not None:  # sorting, the steps, the discs (not Horner)
            _prof.work("r", m * (6 * dT + 18), 6 + 18)
            _prof.work("c", m * (2 * _FIRST_STEPS + 3), 2 * _FIRST_STEPS + 3)
            _prof.work("f", m * (dT + 3), 4)
        slow = np.flatnonzero(~(2.0 * ez <= tol * np.maximum(1.0, np.abs(z))))
        if slow.size:
            zs, es = _polish(cv[slow], exps, nd, crel, z[slow, None].copy())
            z[slow], ez[slow] = zs[:, 0], es[:, 0]
        az = np.abs(z)
        inner = np.minimum(az - ez, ar[:, 0] - d[:, 0])
        lower = np.maximum(nxt, 0.0)
        good = okd & np.isfinite(ez) & (inner > lower) & (2.0 * ez <= tol * np.maximum(1.0, az))
        if _prof._REC is not None:
            _prof.work("r", 16 * m, 16)
            _prof.work("f", m, 1)
        # a complex dominant root: its disc disjoint from the mirror disc
        good &= np.where(cplx, z.imag > ez * (1.0 + 1e-12), np.abs(z.imag) <= ez)
        idx = np.flatnonzero(good)
        if not idx.size:
            return rho, zt, ok, Rout, qout
        Rc = _rouche_radii(e, inner[idx], lower[idx], q[idx])
        done = np.zeros(idx.size, dtype=bool)
        Rbest = np.full(idx.size, np.nan)
        for c in range(Rc.shape[1]):
            todo = np.flatnonzero(~done)
            if not todo.size:
                break
            Rt = Rc[todo, c]
            ii = idx[todo]
            okm, n_in = _margin(Rt, e, r[ii], d[ii], tdev[ii], tail[ii], texps)
            # exactly q roots outside: the outer group's, in the polished discs
            okm &= (n_in == dT - q[ii]) & (Rt < inner[ii]) & (Rt > lower[ii])
            done[todo[okm]] = True
            Rbest[todo[okm]] = Rt[okm]
    sel = idx[done]
    rho[sel] = az[sel]
    zt[sel] = np.where(cplx[sel], z[sel], z[sel].real + 0j)
    ok[sel] = True
    Rout[sel] = Rbest[done]
    qout[sel] = q[sel]
    return rho, zt, ok, Rout, qout


def _box_top_discs(tc, tdev, dT, r):
    """:func:`_top_discs` valid for every polynomial of the box of ``T``
    (coefficients within ``tdev`` of ``tc``): the allowance is added to the
    evaluation error of ``T(r)`` and ``T'(r)``."""
    exps = np.arange(dT, -1, -1)
    with np.errstate(all="ignore"):
        p, dp = _p_and_dp(r, tc, exps)
        ar = np.abs(r) + 0j
        S, dS = _p_and_dp(ar, np.abs(tc), exps)
        D = np.zeros(ar.shape)
        dD = np.zeros(ar.shape)
        x = ar.real
        for j in range(dT + 1):  # sum_j tdev_j x^(dT - j) and its derivative
            dD = dD * x + D
            D = D * x + tdev[:, j, None]
        g = 10.0 * (dT + 1) * np.finfo(float).eps
        num = np.abs(p) + g * S.real + D
        den = np.abs(dp) - g * dS.real - dD
        d = dT * num / np.where(den > 0, den, np.nan) * (1.0 + 16.0 * _U)
    if _prof._REC is not None:
        _prof.work("f", 3 * r.size, 3)
        _prof.work("r", (12 + 4 * (dT + 1)) * r.size, 12 + 4 * (dT + 1))
    return _disjoint(r, d, dT)


#: Samples of the ring count's first level, and the split of an arc it does
#: not decide (:func:`_ring_count`).
_RING_K = 64
_RING_SPLIT = 16

#: Sub-arcs tried first on a split arc (the arcs next to a root of ``T``):
#: most are decided with this many, the rest are split in ``_RING_SPLIT``.
_RING_SPLIT_FIRST = 4

#: Rows per batch of the ring count, and Newton steps locating a crossing
#: (from the linear interpolant of ``chi``; the residual bounds the error).
_RING_CHUNK = 1024
_LOCATE_STEPS = 2

#: Largest change of ``arg T`` over a sub-arc (< pi: the principal value of
#: ``T(z_{k+1}) / T(z_k)`` is then the continuous change).
_ARC_TURN = 1.5


def _ring_count(cv, exps, nd, R, crel):
    r"""Certified zero count in ``|z| < R`` of ``p = z^e T(z) + b`` (a top
    part and one constant tail coefficient), by the crossings of the ray.

    On the circle ``z = R e^{i theta}`` let ``c = z^e T(z) / b``, so that
    ``p = b (1 + c)`` and the count is the winding number of ``1 + c``, i.e.
    the signed number of times ``c`` crosses the ray ``(-inf, -1]``.  Its
    argument ``chi = e theta + arg T - arg b`` increases strictly when ``m =
    e - sum_{|rho_i| > R} R / (|rho_i| - R) > 0`` (``d arg T / d theta = Re
    sum z / (z - rho_i)``, a term ``> 0`` for ``|rho_i| < R``), so ``c``
    crosses the negative axis exactly ``e + n_T(R)`` times, each time
    counter-clockwise, at ``chi = pi (2 j + 1)``, and a crossing counts one
    zero inside when ``lambda = log |c| > 0`` there.  On an arc ``lambda``
    is Lipschitz with ``Lambda = sum_i R / min |z - rho_i|`` (the minimum
    over the arc from its end points, less the chord).

    ``K`` samples: an arc whose mean of ``lambda`` at its ends, less
    ``Lambda h / 2`` and the allowances, is positive holds only crossings
    that count (none needs locating).  Every other arc is split in
    ``_RING_SPLIT``: the unwrapped ``chi`` gives the number of crossings of
    each sub-arc; those of a sub-arc of either certain sign are decided, the
    others located by Newton on ``chi`` and decided by ``lambda`` there
    (within ``Lambda`` times the location error).  The count is ``e +
    n_T`` less the crossings of the split arcs that do not count.

    Every bound holds for every polynomial of the box (``dev = gamma
    |c_j|``, ``gamma = 10 (nd + 1) eps + crel``): the roots of every ``T`` of
    the box lie in the discs of :func:`_box_top_discs`; ``lambda`` and
    ``chi`` move by at most ``2 Delta_T / T_min`` (``Delta_T = sum dev_j
    R^j``, ``T_min = prod (||r_i| - R| - delta_i)``) plus the rounding; a
    crossing near an arc's end, which a member of the box may place on the
    neighbouring arc, has the sign that arc certifies (the allowance
    ``Lambda eta_chi / m``).  Returns ``(count, ok)``.
    """
    m = cv.shape[0]
    count = np.zeros(m, dtype=np.int64)
    ok = np.zeros(m, dtype=bool)
    split = top_split(exps, nd)
    if split is None or m == 0 or len(exps) != split[0] + 2 or int(exps[-1]) != 0:
        return count, ok
    _, e, dT = split
    R = np.asarray(R, dtype=float)
    tc, tdev, _, _ = _parts(cv, exps, nd, crel, split)
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    b = cv[:, -1]
    r = _top_roots(tc, dT)
    d, okd = _box_top_discs(tc, tdev, dT, r)
    with np.errstate(all="ignore"):
        ar = np.abs(r)
        dist = np.abs(ar - R[:, None]) - d
        out = ar > R[:, None]
        mchi = e - np.sum(np.where(out, R[:, None] / dist, 0.0), axis=1)
        tmin = np.prod(dist, axis=1)
        n_T = np.sum(~out, axis=1)
        pw = R[:, None] ** np.arange(dT, -1, -1)[None, :]
        dT_box = (tdev * pw).sum(axis=1)
        S_T = (np.abs(tc) * pw).sum(axis=1)
        eta_T = (2.0 * dT_box + 20.0 * (dT + 1) * np.finfo(float).eps * S_T) / tmin
        lb = np.log(np.abs(b))
        elr = e * np.log(R)
        eta_lam = eta_T + 2.0 * g + 1e-13 * (1.0 + np.abs(elr) + np.abs(lb))
        eta_chi = eta_T + 1e-13 * (2.0 * np.pi * e + 64.0)
        rows = np.flatnonzero(okd & np.all(dist > 0, axis=1) & (mchi > 0.5)
                              & (dT_box < 0.25 * tmin) & (b != 0) & (R > 0)
                              & np.isfinite(elr) & np.isfinite(lb))
    if not rows.size:
        return count, ok
    argb = np.where(b < 0, np.pi, 0.0)
    P = dict(tc=tc[rows], r=r[rows], d=d[rows], R=R[rows], elr=elr[rows], lb=lb[rows],
             argb=argb[rows], mchi=mchi[rows], eta_lam=eta_lam[rows], n_T=n_T[rows],
             eta_chi=eta_chi[rows], e=e, dT=dT)
    lost = np.zeros(rows.size, dtype=np.int64)
    okr = np.zeros(rows.size, dtype=bool)
    with np.errstate(all="ignore"):
        for i in range(0, rows.size, _RING_CHUNK):  # chunks that stay in cache
            sub = slice(i, i + _RING_CHUNK)
            lost[sub], okr[sub] = _ring_arcs({k: (v[sub] if isinstance(v, np.ndarray)
                                                  else v) for k, v in P.items()})
    count[rows] = e + n_T[rows] - lost
    ok[rows] = okr
    return count, ok


def _ring_eval(P, ci, th, t_only=False):
    """``T``, ``lambda`` and the distances ``|z - r_i|`` at angles ``th``
    (rows ``ci`` of ``P``, arrays broadcasting with ``th``); ``T`` alone
    with ``t_only``."""
    z = P["R"][ci] * np.exp(1j * th)
    tc = P["tc"][ci]
    T = np.ones_like(z)
    for j in range(1, P["dT"] + 1):
        T = T * z + tc[..., j]
    if t_only:
        if _prof._REC is not None:
            _prof.work("a", np.size(z), 1)
            _prof.work("c", np.size(z) * (1 + 2 * P["dT"]), 1 + 2 * P["dT"])
        return T
    lam = P["elr"][ci] + np.log(np.abs(T)) - P["lb"][ci]
    dist = [np.abs(z - P["r"][ci][..., i]) for i in range(P["dT"])]
    if _prof._REC is not None:  # exp, R e^{i th}, Horner of T, log |T|, distances
        n, dT = np.size(z), P["dT"]
        _prof.work("a", n, 1)
        _prof.work("c", n * (1 + 2 * dT + dT), 1 + 3 * dT)
        _prof.work("f", n * (2 + dT), 2 + dT)
        _prof.work("r", 2 * n, 2)
    return T, lam, dist


def _arc_lipschitz(P, ci, dist0, dist1, h):
    """``Lambda`` (bound of ``|lambda'|``) and ``M`` (of ``|lambda''|``) of arcs
    of length ``h`` from their end points' distances to ``T``'s roots: with
    ``n`` the nearest approach of a root's disc to the arc, ``|d/dtheta log
    |z - rho|| <= R / n`` and ``|d^2/dtheta^2 log |z - rho|| <= R / n + R^2 /
    n^2``."""
    R = P["R"][ci]
    Rh = R * h
    lip = m2 = None
    # in place (the same operations in the same order as
    # lip += q; m2 += q + q * q with near = 0.5 (d0 + d1 - R h) - delta)
    for i in range(P["dT"]):
        near = np.add(dist0[i], dist1[i])
        near -= Rh
        near *= 0.5
        near -= P["d"][ci][..., i]
        q = np.divide(R, near)
        q[~(near > 0)] = np.inf
        if lip is None:
            lip = q.copy()
            m2 = q.copy()
        else:
            lip += q
            m2 += q
        q *= q
        m2 += q
    if lip is None:
        lip = m2 = 0.0
    if _prof._REC is not None:
        _prof.work("r", 11 * P["dT"] * np.size(lip), 11 * P["dT"])
    return lip, m2


def _arc_slack(P, ci, lip, h):
    """The allowances of an arc's bounds: rounding and the box, and the
    location of a crossing near its ends (``Lambda eta_chi / m``)."""
    if _prof._REC is not None:
        _prof.work("r", 3 * np.size(lip), 3)
    return P["eta_lam"][ci] + lip * P["eta_chi"][ci] / P["mchi"][ci]


def _arc_bounds(lam0, lam1, lip, m2, h):
    """Lower and upper bounds of ``lambda`` over arcs from its end values:
    the better of the Lipschitz bound (``mean -+ Lambda h / 2``) and the
    linear interpolant's error (``M h^2 / 8``)."""
    # in place: the operations of mid = 0.5 (lam0 + lam1), c = 0.125 m2 h h,
    # lo = max(mid - 0.5 lip h, min(lam0, lam1) - c), hi likewise
    mid = np.add(lam0, lam1)
    mid *= 0.5
    c = np.multiply(m2, 0.125)
    c *= h
    c *= h
    hl = np.multiply(lip, 0.5)
    hl *= h
    lo = np.subtract(mid, hl)
    t = np.minimum(lam0, lam1)
    t -= c
    np.maximum(lo, t, out=lo)
    hi = np.add(mid, hl, out=mid)
    np.maximum(lam0, lam1, out=t)
    t += c
    np.minimum(hi, t, out=hi)
    if _prof._REC is not None:
        _prof.work("r", 17 * np.size(lo), 17)
    return lo, hi


def _arc_crossings(P, ci, t0, c0, c1, T0, width, unk, n_s, jlo):
    """Locate and decide the crossings of the arcs ``unk`` (of ``n_s``
    crossings each, the first target ``pi (2 (jlo + 1) + 1)``): returns per
    arc the number that do not count, and ``ok`` (all decided)."""
    e = P["e"]
    lost = np.zeros(ci.size, dtype=np.int64)
    good = np.ones(ci.size, dtype=bool)
    a_i = np.flatnonzero(unk & (n_s > 0))
    if not a_i.size:
        return lost, good
    reps = n_s[a_i]
    a_i = np.repeat(a_i, reps)
    first = np.concatenate([[0], np.cumsum(reps)[:-1]])
    kth = np.arange(a_i.size) - np.repeat(first, reps)
    tau = np.pi * (2.0 * (jlo[a_i] + 1 + kth) + 1.0)
    q0, q1, s0, Tq0 = c0[a_i], c1[a_i], t0[a_i], T0[a_i]
    row = ci[a_i]
    w = width if np.ndim(width) == 0 else width[a_i]
    tq = s0 + w * np.clip((tau - q0) / (q1 - q0), 0.0, 1.0)
    R = P["R"][row]
    tc = P["tc"][row]
    if _prof._REC is not None:  # per step: exp, Horner of T and T', the angle
        n, dT = tq.size, P["dT"]
        _prof.work("a", n * (2 * _LOCATE_STEPS + 1), 2 * _LOCATE_STEPS + 1)
        _prof.work("c", n * _LOCATE_STEPS * (4 * dT + 6), _LOCATE_STEPS * (4 * dT + 6))
        _prof.work("r", n * (_LOCATE_STEPS * 8 + 14 + 6 * dT), _LOCATE_STEPS * 8 + 14)
        _prof.work("f", n * 2, 2)
    for _ in range(_LOCATE_STEPS):  # Newton on chi(theta) = tau
        zq = R * np.exp(1j * tq)
        Tq = np.ones_like(zq)
        dTq = np.zeros_like(zq)
        for j in range(1, P["dT"] + 1):
            dTq = dTq * zq + Tq
            Tq = Tq * zq + tc[:, j]
        res = q0 + e * (tq - s0) + np.angle(Tq / Tq0) - tau
        tq = np.clip(tq - res / (e + (zq * dTq / Tq).real), s0 - w, s0 + 2.0 * w)
    Tq, lq, dq = _ring_eval(P, row, tq)
    res = np.abs(q0 + e * (tq - s0) + np.angle(Tq / Tq0) - tau)
    dth = (res + 2.0 * P["eta_chi"][row]) / P["mchi"][row]
    lipq = 0.0  # Lambda over the distance dth from the located point
    for i in range(P["dT"]):
        near = dq[i] - R * dth - P["d"][row][:, i]
        lipq = lipq + np.where(near > 0, R / near, np.inf)
    marg = lipq * dth + P["eta_lam"][row]
    pos = lq - marg > 0
    neg = lq + marg < 0
    fine = (pos | neg) & np.isfinite(lq) & (np.abs(tq - s0) <= 2.0 * w)
    np.logical_and.at(good, a_i, fine)
    np.add.at(lost, a_i, neg.astype(np.int64))
    return lost, good


def _arc_counts(c_start, c_end, step, e, width, j_end):
    """Crossings of arcs from the canonical ``chi`` at their ends and the
    change of ``arg T`` over them (snapped to the end's value; ``j_end`` the
    end's turn index where given, not nan)."""
    c1 = c_start + e * width + step
    c1 = c_end + 2.0 * np.pi * np.round((c1 - c_end) / (2.0 * np.pi))
    jlo = np.floor((c_start - np.pi) / (2.0 * np.pi))
    jhi = np.floor((c1 - np.pi) / (2.0 * np.pi))
    jhi = np.where(np.isnan(j_end), jhi,
                   j_end + np.round((c1 - c_end) / (2.0 * np.pi)))
    return c1, jlo, (jhi - jlo).astype(np.int64)


def _ring_level1(P, K):
    """``lambda`` at ``K + 1`` angles ``2 pi s / K`` from the roots of ``T``
    (real arithmetic: ``|z - r|^2 = R^2 + |r|^2 - 2 R (x cos + y sin)``),
    with its allowance (the roots' discs and the rounding of the distances),
    and the distances ``|z - r_i|``."""
    th = 2.0 * np.pi / K * np.arange(K + 1)
    cs, sn = np.cos(th)[None, :], np.sin(th)[None, :]
    R = P["R"][:, None]
    R2 = R * R
    prod = allow = None
    dist = []
    cs[0, K], sn[0, K] = 1.0, 0.0  # the same point as theta = 0
    R2x = 2.0 * R
    # in place, the operations of q = max(a2 - 2 R (x cos + y sin), 0),
    # prod *= q, allow += dd / (di - dd) + 8 u a2 / q in this order
    for i in range(P["dT"]):
        ri = P["r"][:, i]
        x, y = ri.real[:, None], ri.imag[:, None]
        a2 = R2 + (x * x + y * y)
        q = np.multiply(x, cs)
        q += y * sn
        q *= R2x
        np.subtract(a2, q, out=q)
        np.maximum(q, 0.0, out=q)
        di = np.sqrt(q)
        dist.append(di)
        dd = P["d"][:, i, None]
        t = np.subtract(di, dd)
        np.divide(dd, t, out=t)
        if allow is None:
            allow = t
        else:
            allow += t
        allow += (8.0 * _U * a2) / q
        if prod is None:
            prod = q
        else:
            prod *= q
    lam = np.log(prod, out=prod)
    lam *= 0.5
    lam += (P["elr"] - P["lb"])[:, None]
    allow[~(np.isfinite(allow) & (allow >= 0))] = np.inf
    if _prof._REC is not None:  # per root: the distance (real), its allowance
        n, dT = lam.size, P["dT"]
        _prof.work("r", n * (13 * dT + 9), 13 * dT + 9)
        _prof.work("f", n * (dT + 2), dT + 2)
    t = np.abs(lam)
    t *= 1e-14
    allow += t
    return lam, allow, dist


def _ring_arcs(P):
    """Crossings that do not count, per row, and ``ok`` (see :func:`_ring_count`)."""
    m = P["R"].size
    K, L = _RING_K, _RING_SPLIT
    h = 2.0 * np.pi / K
    e = P["e"]
    rows = np.arange(m)[:, None]
    lam, allow, dist = _ring_level1(P, K)
    lip, m2 = _arc_lipschitz(P, rows, [x[:, :-1] for x in dist], [x[:, 1:] for x in dist],
                             h)
    lo, hi = _arc_bounds(lam[:, :-1], lam[:, 1:], lip, m2, h)
    slack = _arc_slack(P, rows, lip, h) + np.maximum(allow[:, :-1], allow[:, 1:])
    lost = np.zeros(m, dtype=np.int64)
    ok = np.all(np.isfinite(lam), axis=1)
    # T itself at the ends of the arcs not certified positive
    cand = ~(lo - slack > 0) & ok[:, None]
    ends = np.flatnonzero(cand.any(axis=1))
    T = np.full((m, K + 1), np.nan + 0j)
    if ends.size:
        need = np.zeros((m, K + 1), dtype=bool)
        need[:, :-1] |= cand
        need[:, 1:] |= cand
        need[:, 0] |= need[:, K]  # theta = 2 pi: the sample at 0
        need[:, K] = False
        ri_, si_ = np.nonzero(need)
        T[ri_, si_] = _ring_eval(P, ri_, h * si_, t_only=True)
        T[:, K] = T[:, 0]
    ci, si = np.nonzero(~(lo - slack > 0) & ok[:, None])
    if not ci.size:
        return lost, ok
    argb = P["argb"][ci]
    if _prof._REC is not None:  # the arcs' chi at both ends, their turn indices
        _prof.work("a", 3 * ci.size, 3)
        _prof.work("r", 24 * ci.size, 24)
    c_start = e * (h * si) + np.angle(T[ci, si]) - argb
    # the end 2 pi is the start 0 one turn of chi on: the same value there
    # (a crossing at theta = 0, a real root's direction, is counted once)
    last = si + 1 == K
    c0 = np.angle(T[ci, 0]) - argb
    c_end = np.where(last, c0 + 2.0 * np.pi * (e + P["n_T"][ci]),
                     e * (h * (si + 1)) + np.angle(T[ci, np.minimum(si + 1, K - 1)]) - argb)
    # ... and its whole number of turns exactly: floor((chi - pi) / 2 pi) at
    # 2 pi is the one at 0 plus e + n_T, not a rounded quotient.  Every other
    # end takes the turn index of its own canonical chi (the next arc's start,
    # the same double), so that the arcs' counts telescope: a crossing on a
    # sample (theta = pi: c real there) was counted by both arcs or neither
    # when the end's index came from chi shifted by whole turns (rounding)
    j_end = np.where(last, np.floor((c0 - np.pi) / (2.0 * np.pi)) + (e + P["n_T"][ci]),
                     np.floor((c_end - np.pi) / (2.0 * np.pi)))
    whole = lip[ci, si] * h <= _ARC_TURN
    # arcs of small Lipschitz bound: their crossings from chi at the ends;
    # lost when the arc is certified negative, else located one by one
    a = np.flatnonzero(whole)
    if a.size:
        ca, sa = ci[a], si[a]
        step = np.angle(T[ca, sa + 1] / T[ca, sa])
        c1, jlo, n_s = _arc_counts(c_start[a], c_end[a], step, e, h, j_end[a])
        neg = hi[ca, sa] + slack[ca, sa] < 0
        l2, g2 = _arc_crossings(P, ca, h * sa, c_start[a], c1, T[ca, sa], h, ~neg, n_s, jlo)
        np.logical_and.at(ok, ca, g2 & (n_s >= 0) & (n_s <= 8))
        np.add.at(lost, ca, np.where(neg, n_s, l2))
    # the others (near a root of T): split in sub-arcs, the same there;
    # _RING_SPLIT_FIRST sub-arcs first, _RING_SPLIT where that does not decide
    a = np.flatnonzero(~whole)
    if not a.size:
        return lost, ok
    ci, si, c_start, c_end, j_end = ci[a], si[a], c_start[a], c_end[a], j_end[a]
    sub_lost, good = _split_arcs(P, ci, si, c_start, c_end, j_end, _RING_SPLIT_FIRST)
    again = np.flatnonzero(~good)
    if again.size:
        sub_lost[again], good[again] = _split_arcs(P, ci[again], si[again], c_start[again],
                                                   c_end[again], j_end[again], L)
    np.logical_and.at(ok, ci, good)
    np.add.at(lost, ci, sub_lost)
    return lost, ok


def _split_arcs(P, ci, si, c_start, c_end, j_end, L):
    """The arcs ``si`` of rows ``ci`` (``chi`` canonical at their ends, the
    end's turn index ``j_end``) split in ``L`` sub-arcs: per arc the
    crossings that do not count and ``good`` (every sub-arc decided)."""
    e = P["e"]
    h = 2.0 * np.pi / _RING_K
    hs = h / L
    ths = h * si[:, None] + hs * np.arange(L + 1)[None, :]
    cc = ci[:, None]
    Ts, lams, dists = _ring_eval(P, cc, ths)
    lips, m2s = _arc_lipschitz(P, cc, [x[:, :-1] for x in dists], [x[:, 1:] for x in dists],
                               hs)
    steps = np.angle(Ts[:, 1:] / Ts[:, :-1])
    if _prof._REC is not None:  # the sub-arcs' steps, chi, turn indices, tests
        _prof.work("a", steps.size, 1)
        _prof.work("c", steps.size, 1)
        _prof.work("r", 20 * steps.size, 20)
    chi = c_start[:, None] + np.concatenate(
        [np.zeros((ci.size, 1)), np.cumsum(e * hs + steps, axis=1)], axis=1)
    chi[:, -1] = c_end + 2.0 * np.pi * np.round((chi[:, -1] - c_end) / (2.0 * np.pi))
    jall = np.floor((chi - np.pi) / (2.0 * np.pi))
    jall[:, -1] = np.where(np.isnan(j_end), jall[:, -1],
                           j_end + np.round((chi[:, -1] - c_end) / (2.0 * np.pi)))
    jlo = jall[:, :-1]
    n_k = (jall[:, 1:] - jlo).astype(np.int64)
    slo, shi = _arc_bounds(lams[:, :-1], lams[:, 1:], lips, m2s, hs)
    sl = _arc_slack(P, cc, lips, hs)
    splus = slo - sl > 0
    sminus = shi + sl < 0
    good = (np.all(lips * hs <= _ARC_TURN, axis=1) & np.all(np.isfinite(chi), axis=1)
            & np.all((n_k >= 0) & (n_k <= 3), axis=1))
    sub_lost = np.sum(np.where(sminus, n_k, 0), axis=1)
    A = ci.size
    sub_row = np.repeat(ci, L)
    l2, g2 = _arc_crossings(P, sub_row, ths[:, :-1].ravel(), chi[:, :-1].ravel(),
                            chi[:, 1:].ravel(), Ts[:, :-1].ravel(), hs,
                            (~splus & ~sminus).ravel(), n_k.ravel(), jlo.ravel())
    sub_lost = sub_lost + l2.reshape(A, L).sum(axis=1)
    good &= g2.reshape(A, L).all(axis=1)
    return sub_lost, good


#: Directions sampled on the upper half circle by :func:`ring_starts`.
_RING_DIRS = 16


def ring_starts(cv, exps, nd, n=5):
    r"""Warm starts (m, n) on the delay ring of ``p = z^e T(z) + b``: the
    ``n`` branches of ``z^e = -b / T(z)`` nearest the direction where the
    ring's radius ``rho(theta) = (|b| / |T(rho e^{i theta})|)^{1/e}`` is
    largest (sampled at :data:`_RING_DIRS` directions of the upper half,
    two fixed-point steps in ``rho``).  The dominant root of a cell whose
    ring is outside ``T``'s roots is one of them; nothing is concluded from
    the starts (nan where the structure does not apply)."""
    m = cv.shape[0]
    out = np.full((m, n), np.nan + 0j)
    split = top_split(exps, nd)
    if split is None or m == 0 or len(exps) != split[0] + 2 or int(exps[-1]) != 0:
        return out
    i, e, dT = split
    tc = np.zeros((m, dT + 1))
    for col in range(i + 1):
        tc[:, int(nd - exps[col])] = cv[:, col]
    b = cv[:, -1]
    th = np.pi * (np.arange(_RING_DIRS) + 0.5) / _RING_DIRS
    w = np.exp(1j * th)[None, :]
    with np.errstate(all="ignore"):
        lb = np.log(np.abs(b))[:, None]
        rho = np.ones((m, th.size))
        for _ in range(2):
            z = rho * w
            T = np.ones_like(z)
            for j in range(1, dT + 1):
                T = T * z + tc[:, j, None]
            rho = np.exp((lb - np.log(np.abs(T))) / e)
        k = np.argmax(np.where(np.isfinite(rho), rho, -np.inf), axis=1)
        rows = np.arange(m)
        ts = th[k]
        rs = rho[rows, k]
        z = rs * np.exp(1j * ts)
        T = np.ones_like(z)
        for j in range(1, dT + 1):
            T = T * z + tc[:, j]
        chi = e * ts + np.angle(T) - np.where(b < 0, np.pi, 0.0)
        off = np.pi - np.mod(chi, 2.0 * np.pi)  # to the nearest branch above
        ks = np.arange(n) - (n - 1) // 2
        tb = ts[:, None] + (off[:, None] + 2.0 * np.pi * ks[None, :]) / e
        zb = rs[:, None] * np.exp(1j * tb)
        for _ in range(2):  # fixed point on each branch
            T = np.ones_like(zb)
            for j in range(1, dT + 1):
                T = T * zb + tc[:, j, None]
            ang = (np.angle(-b)[:, None] - np.angle(T)) / e
            # keep each branch: the angle nearest tb
            base = tb - ang
            ang = ang + 2.0 * np.pi / e * np.round(base / (2.0 * np.pi / e))
            zb = np.exp((lb - np.log(np.abs(T))) / e) * np.exp(1j * ang)
        out[:] = np.where(np.isfinite(zb), zb, np.nan)
    if _prof._REC is not None:  # 2 fixed-point steps on 16 directions, 2 on n branches
        nd_ = m * _RING_DIRS * 2
        nb_ = m * n * 2
        _prof.work("c", (nd_ + nb_) * (2 * dT + 1), 4 * (2 * dT + 1))
        _prof.work("f", 2 * nd_ + 2 * nb_, 8)
        _prof.work("a", nd_ + 4 * nb_, 6)
        _prof.work("r", 4 * nd_ + 10 * nb_, 24)
    return np.where(out.imag < 0, out.conj(), out)
