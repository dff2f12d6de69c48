r"""The delay ring's certified zero count and warm starts, for ``z^e T(z) + b``.

The second kernel of the delay lines of :mod:`analysis.polydelay` (a top
part ``T`` of low degree above an exponent gap, one constant tail
coefficient ``b``): the number of zeros inside a circle between two roots
of nearly equal modulus, by the crossings of the ray ``(-inf, -1]`` by
``z^e T / b`` (:func:`_ring_count`; every bound over the coefficients'
rounding box), and warm starts on the ring (:func:`ring_starts`).  Used by
the cluster stage's circle count (:func:`analysis.polycluster._count_inside`)
and the nodes route (:mod:`analysis.polynodes`); every name stays
importable from :mod:`analysis.polydelay`.

References: P. Henrici, Applied and Computational Complex Analysis I
(1974), the argument principle and Thm. 6.4e (inclusion discs).
"""

from __future__ import annotations

import numpy as np

from . import polyprofile as _prof
from .polyarcs import closed_arcs
from .polydelay import (_disjoint, _pair_rows, _parts, _top2_discs, _top_coefficients,
                        _top_roots, _top_values, ring_split)
from .polystab import _U, _rall, _rprod, _rsum

__all__ = ["ring_starts", "ring_pair_starts"]


def _box_top_discs(tc, tdev, dT, r):
    """:func:`_top_discs` valid for every polynomial of the box of ``T``
    (coefficients within ``tdev`` of ``tc``): the allowance is added to the
    evaluation error of ``T(r)`` and ``T'(r)`` (``dT <= 2`` by the explicit
    ``T = (z + t_1) z + t_2``, ``T' = 2 z + t_1``, as :func:`_top_discs`)."""
    with np.errstate(all="ignore"):
        ar = np.abs(r)
        if dT == 2 and _pair_rows(r):  # the second column in real arithmetic
            return _top2_discs(tc, r, ar, tdev)
        p, dp, S, dS = _top_values(tc, dT, r, ar)
        if dT == 1:
            D = tdev[:, 0, None] * ar + tdev[:, 1, None]
            dD = np.broadcast_to(tdev[:, 0, None], ar.shape)
        elif dT == 2:
            d0, d1, d2 = tdev[:, 0, None], tdev[:, 1, None], tdev[:, 2, None]
            D = (d0 * ar + d1) * ar + d2
            dD = 2.0 * d0 * ar + d1
        else:
            D = np.zeros(ar.shape)
            dD = np.zeros(ar.shape)
            x = ar
            for j in range(dT + 1):  # sum_j tdev_j x^(dT - j) and its derivative
                dD = dD * x + D
                D = D * x + tdev[:, j, None]
        g = 10.0 * (dT + 1) * np.finfo(float).eps
        num = np.abs(p) + g * S + D
        den = np.abs(dp) - g * dS - dD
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

    For ``deg T <= 2`` the bad set's arcs are first found in closed form
    (:func:`analysis.polyarcs.closed_arcs`: no sample, no monotone ``chi``
    needed); the sampled arcs above take the rows it leaves (with ``m >
    0.5``).
    """
    m = cv.shape[0]
    count = np.zeros(m, dtype=np.int64)
    ok = np.zeros(m, dtype=bool)
    split = ring_split(exps, nd)
    if split is None or m == 0:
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
        mchi = e - _rsum(np.where(out, R[:, None] / dist, 0.0))
        tmin = _rprod(dist)
        n_T = _rsum((~out).astype(np.int64))
        pw = np.empty((m, dT + 1))  # R^(dT - j)
        pw[:, dT] = 1.0
        for j in range(dT - 1, -1, -1):
            pw[:, j] = pw[:, j + 1] * R
        dT_box = _rsum(tdev * pw)
        S_T = _rsum(np.abs(tc) * pw)
        eta_T = (2.0 * dT_box + 20.0 * (dT + 1) * np.finfo(float).eps * S_T) / tmin
        lb = np.log(np.abs(b))
        elr = e * np.log(R)
        eta_lam = eta_T + 2.0 * g + 1e-13 * (1.0 + np.abs(elr) + np.abs(lb))
        eta_chi = eta_T + 1e-13 * (2.0 * np.pi * e + 64.0)
        # the closed form needs no monotone chi; the sampled arcs do (mchi)
        rows = np.flatnonzero(okd & _rall(dist > 0)
                              & (dT_box < 0.25 * tmin) & (b != 0) & (R > 0)
                              & np.isfinite(elr) & np.isfinite(lb))
    if not rows.size:
        return count, ok
    argb = np.where(b < 0, np.pi, 0.0)
    P = dict(tc=tc, r=r, d=d, R=R, elr=elr, lb=lb, argb=argb, mchi=mchi, eta_lam=eta_lam,
             n_T=n_T, eta_chi=eta_chi, ar=ar, dist=dist, tmin=tmin)
    if rows.size < m:  # (all rows: no gathers)
        P = {k: v[rows] for k, v in P.items()}
    P.update(e=e, dT=dT)
    # first the bad set's arcs in closed form (deg T <= 2, analysis.polyarcs);
    # the sampled arcs for the rows it leaves
    lost, okr = closed_arcs(P)
    rest = np.flatnonzero(~okr & (P["mchi"] > 0.5))
    if rest.size:
        Q = {k: (v[rest] if isinstance(v, np.ndarray) else v) for k, v in P.items()}
        with np.errstate(all="ignore"):
            for i in range(0, rest.size, _RING_CHUNK):  # chunks that stay in cache
                sub = slice(i, i + _RING_CHUNK)
                lost[rest[sub]], okr[rest[sub]] = _ring_arcs(
                    {k: (v[sub] if isinstance(v, np.ndarray) else v) for k, v in Q.items()})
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
    split = ring_split(exps, nd)
    if split is None or m == 0:
        return out
    i, e, dT = split
    tc = _top_coefficients(cv, exps, nd, i, dT)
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


def _widest_cos(tc, dT, lb2, e, steps=3, with_log=False):
    r"""``cos`` of the direction where the delay ring of ``z^e T(z) + b``
    (``deg T = dT <= 2``) is widest, and the ring's radius there: at a fixed
    radius ``r``, ``|T(r e^{i theta})|^2`` is a quadratic ``Q_r`` in ``cos
    theta`` (:mod:`analysis.polyarcs`), least at its vertex (clipped to
    ``[-1, 1]``) or an end; ``r <- (|b|^2 / min Q_r)^{1 / 2e}`` from ``r =
    1``, ``steps`` times (a contraction of ratio about ``dT / e``).
    ``lb2 = log b^2``.  Estimates only (warm starts).  ``with_log``: also
    ``log r`` (the exponent of the last step, no ``log`` call)."""
    m = tc.shape[0]
    t1 = tc[:, 1]
    t2 = tc[:, 2] if dT == 2 else np.zeros(m)
    r = np.ones(m)
    c = np.ones(m)
    # (written as in-place updates of fresh temporaries, the loop's constant
    # products 4 t2, 2 t1, t1 t1 formed once: the same operations and values
    # as a = 4 t2 r2, bq = 2 t1 r (r2 + t2), k = (r2 - t2)^2 + t1 t1 r2,
    # c_v = -bq / (2 a), Q = (a c + bq) c + k, lr = (lb2 - log Q) / (2 e))
    t2x4 = 4.0 * t2
    t1x2 = 2.0 * t1
    if dT == 2:
        t1sq = t1 * t1
    for _ in range(steps):
        r2 = r * r
        if dT == 2:
            a = t2x4 * r2
            bq = t1x2 * r
            w = r2 + t2
            bq *= w
            k = r2 - t2
            np.multiply(k, k, out=k)  # (x ** 2 is x * x)
            np.multiply(t1sq, r2, out=w)
            k += w
        else:
            a = np.zeros(m)
            bq = t1x2 * r
            k = t1 * t1
            k += r2  # r2 + t1 t1
        den = a * 2.0
        np.copyto(den, np.nan, where=~(a > 0))
        cv_ = np.negative(bq)
        cv_ /= den
        c = np.where(np.abs(cv_) < 1.0, cv_, np.where(bq < 0, 1.0, -1.0))
        Q = a * c
        Q += bq
        Q *= c
        Q += k
        lr = np.log(Q)
        np.subtract(lb2, lr, out=lr)
        lr /= 2.0 * e
        r = np.exp(lr)
    if _prof._REC is not None:
        _prof.work("r", m * 22 * steps, 22 * steps)
        _prof.work("f", m * 2 * steps, 2 * steps)
    return (c, r, lr) if with_log else (c, r)


def _cis_small(x):
    """``(cos x, sin x)`` by their Taylor series to ``x^13`` (error below
    2e-11 for ``|x| <= 1``), ``numpy.cos``/``numpy.sin`` where ``|x| > 1``
    or not finite: for the warm starts of :func:`ring_pair_starts` (numpy's
    double ``cos``/``sin`` cost ~20 ns an element here, these products
    ~1 ns)."""
    x2 = x * x
    # the Horner forms 1 + x2 (-1/2 + x2 (1/24 + ...)) and x (1 + x2 (-1/6
    # + ...)) written as in-place updates from the innermost term (the same
    # operations: a sum or product with a constant commutes, bitwise)
    c = x2 / 479001600
    for k in (-1.0 / 3628800, 1.0 / 40320, -1.0 / 720, 1.0 / 24, -1.0 / 2):
        c += k
        c *= x2
    c += 1.0
    s = x2 / 6227020800
    for k in (-1.0 / 39916800, 1.0 / 362880, -1.0 / 5040, 1.0 / 120, -1.0 / 6):
        s += k
        s *= x2
    s += 1.0
    s *= x
    big = ~(np.abs(x) <= 1.0)
    if big.any():
        c[big], s[big] = np.cos(x[big]), np.sin(x[big])
    return c, s


#: Fixed-point steps of :func:`ring_pair_starts` on each branch.
_PAIR_FIXED = 2


def ring_pair_starts(cv, exps, nd):
    r"""Two warm starts (m, 2) on the delay ring of ``p = z^e T(z) + b``
    (``deg T <= 2``): the two distinct roots (``Im >= 0``) the ring's shape
    puts largest.  The widest direction in closed form
    (:func:`_widest_cos`), the branches of ``z^e = -b / T(z)`` nearest it
    and one either side, two fixed-point steps on each (as
    :func:`ring_starts`), folded to ``Im >= 0``; a branch within ``pi / (2
    e)`` of a larger one (the mirror of a branch next to the real axis) is
    dropped.  Warm starts only: nothing is concluded from them (nan where
    the structure does not apply or none is finite; ``deg T > 2`` takes the
    two largest of :func:`ring_starts`)."""
    m = cv.shape[0]
    out = np.full((m, 2), np.nan + 0j)
    split = ring_split(exps, nd)
    if split is None or m == 0:
        return out
    i, e, dT = split
    with np.errstate(all="ignore"):
        if dT > 2:
            zb = ring_starts(cv, exps, nd, n=3)
        else:
            tc = _top_coefficients(cv, exps, nd, i, dT)
            b = cv[:, -1]
            lb2 = np.log(b * b)
            c, r = _widest_cos(tc, dT, lb2, e)
            s = np.sqrt(np.maximum(1.0 - c * c, 0.0))
            ts = np.arctan2(s, c)
            z = r * c + 1j * (r * s)
            T = z + tc[:, 1]
            if dT == 2:
                T = T * z + tc[:, 2]
            argb = np.where(b < 0, np.pi, 0.0)
            chi = e * ts + np.angle(T) - argb
            # to the nearest branch (chi mod 2 pi by floor: np.mod costs ~18 ns
            # an element here)
            off = np.pi - (chi - (2.0 * np.pi) * np.floor(chi / (2.0 * np.pi)))
            ks = 2.0 * np.pi * np.arange(-1, 2) / e
            tb = ts[:, None] + (off / e)[:, None] + ks[None, :]
            # e^{i angle} of the branches by the addition theorem from theta*
            # (c, s), off / e and the branch spacing, then turned by each
            # step's change of angle (no cos / sin calls on the 3 m angles)
            co, so = _cis_small(off / e)
            ca, sa = (c * co - s * so)[:, None], (s * co + c * so)[:, None]
            ck, sk = np.cos(ks)[None, :], np.sin(ks)[None, :]
            ur, ui = ca * ck - sa * sk, sa * ck + ca * sk
            t1 = tc[:, 1, None]
            t2 = tc[:, 2, None] if dT == 2 else 0.0
            amb = (np.pi - argb)[:, None]  # arg(-b)
            w = 2.0 * np.pi / e
            rb, ang = r[:, None], tb
            for _ in range(_PAIR_FIXED):  # fixed point on each branch (ring_starts')
                x, y = rb * ur, rb * ui
                if dT == 2:  # T = z^2 + t1 z + t2 in real arithmetic
                    Tr = (x + t1) * x - y * y + t2
                    Ti = (2.0 * x + t1) * y
                else:
                    Tr, Ti = x + t1, y
                an = (amb - np.arctan2(Ti, Tr)) / e
                an = an + w * np.round((tb - an) / w)
                cd, sd = _cis_small(an - ang)
                ur, ui = ur * cd - ui * sd, ur * sd + ui * cd
                ang = an
                rb = np.exp((lb2[:, None] - np.log(Tr * Tr + Ti * Ti)) / (2.0 * e))
            zb = np.empty(tb.shape, dtype=complex)
            zb.real = rb * ur
            zb.imag = np.abs(rb * ui)  # folded to Im >= 0
            if _prof._REC is not None:  # per branch and step: T, the angle's
                # turn (_cis_small: 30 products), log, exp, atan2; once per row:
                # theta*'s T and chi, the addition theorem, the sort below
                n3 = m * 3
                _prof.work("r", n3 * (50 * _PAIR_FIXED + 8) + m * 70, 50 * _PAIR_FIXED + 78)
                _prof.work("f", n3 * 2 * _PAIR_FIXED + m * 3, 2 * _PAIR_FIXED + 3)
                _prof.work("a", n3 * _PAIR_FIXED + m, _PAIR_FIXED + 1)
        # the largest two distinct (a mirror next to the real axis dropped):
        # the three columns sorted by modulus (three exchanges), then the
        # first two not within pi / (2 e) of a larger one
        zs = [zb[:, j] for j in range(3)]
        az = [np.abs(x) for x in zs]
        az = [np.where(np.isfinite(a), a, -np.inf) for a in az]
        for i, j in ((0, 1), (1, 2), (0, 1)):
            sw = az[j] > az[i]
            zs[i], zs[j] = np.where(sw, zs[j], zs[i]), np.where(sw, zs[i], zs[j])
            az[i], az[j] = np.where(sw, az[j], az[i]), np.where(sw, az[i], az[j])
        near = 0.5 * np.pi / e
        f0, f1, f2 = (np.isfinite(a) for a in az)
        k1 = f1 & ~(f0 & (np.abs(zs[1] - zs[0]) < near * az[0]))
        k2 = f2 & ~(f0 & (np.abs(zs[2] - zs[0]) < near * az[0])) & ~(
            k1 & (np.abs(zs[2] - zs[1]) < near * az[1]))
        out[:, 0] = np.where(f0, zs[0], np.nan)
        out[:, 1] = np.where(k1, zs[1], np.where(k2, zs[2], np.nan))
    return out
