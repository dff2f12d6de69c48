r"""Certified spectral radius from Newton candidates and one circle count.

The second stage of :func:`analysis.polyradius._radius_nodes` for the grid
cells its node certificates leave undecided (the cone's logit ``k_d`` axis
near 1: far nodes, Newton that does not converge, or Newton that lands on a
non-dominant root of a cluster of nearly equal modulus).  Each cell gets a
few warm starts (its neighbours' certified dominant roots, the nearest
node's outermost roots, its own Newton iterate); every start is polished by
Newton's method, and the result is certified by

* the **Newton inclusion discs**: for any ``z`` the disc ``|w - z| <= nd
  (|p(z)| + gamma S) / (|p'(z)| - gamma S')`` holds a root of the
  degree-``nd`` polynomial ``p`` (``p'/p = sum 1/(z - r_i)``; ``S``, ``S'``
  the sums ``sum |c_j| |z|^{e_j}`` of ``p`` and ``p'``, ``gamma = 10 (nd +
  1) eps`` plus the coefficients' own relative error the Horner rounding
  bound).  After removing discs that overlap a larger one, the discs left
  are pairwise disjoint; with their mirror images (a disc with ``Im z >
  e`` is disjoint from its mirror, which holds the conjugate root) they
  hold at least ``q = sum_i k_i`` distinct roots (``k_i = 2`` for such a
  pair, else 1);
* **one count** on a circle ``|w| = R`` below the discs kept (all outside
  it): the argument principle over the box of the cell's polynomial with
  its rounding allowance (:func:`analysis.popstab._unit_circle_count` on
  ``p(R w)``, with local refinement of the arcs), which proves exactly
  ``nd - q`` zeros inside.  Then exactly ``q`` roots lie outside, one in
  each disc, so ``rho = max_i |r_i|`` lies in ``[max_i (|z_i| - e_i),
  max_i (|z_i| + e_i)]``.

A cell is accepted when every disc kept has ``2 e <= 1e-9 max(1, rho)``
(the tolerance of the other routes).  A wrong warm start (a non-dominant
root) cannot give a wrong answer: a root outside ``R`` that no disc holds
makes the count disagree, and the next radius (below one more candidate) is
tried.  ``R`` is the middle of the gap below the ``t``-th largest distinct
candidate, ``t = 1, 2, 3`` in turn.

References: P. Henrici, Applied and Computational Complex Analysis I
(1974) (argument principle; inclusion discs); M. Marden, Geometry of
Polynomials (1966).
"""

from __future__ import annotations

import math

import numpy as np

from . import polyprofile as _prof
from .polydelay import _rouche_top_count
from .polyring import _ring_count
from .polystab import (_NEWTON_MAX_ITER, _RHO_TOL, _STEP_STOP, _U, _p_and_dp, _step_disc, _take,
                       _take_cols)

__all__ = []

#: Newton steps from a warm start (a neighbour's root converges in 3-5; a
#: node 8 rows away on the cone's logit axis needs up to ~15).
_STEPS = 2 * _NEWTON_MAX_ITER

#: Radii tried per cell: below the 1st, 2nd, 3rd largest distinct candidate.
_TRIES = 3

#: The stop of :func:`_polish` for the starts whose step disc at
#: ``_STEP_STOP`` is not accepted (a near-double root, where Newton is
#: slower): the former rule, every step below ``1e-15 |z|``.
_STEP_FINAL = 1e-15

#: Rows per call of the circle count.
_COUNT_BATCH = 512

#: Outermost roots of the nearest node used as warm starts (upper half plane).
NODE_STARTS = 6

#: Largest degree whose counts try Schur-Cohn first (the table route's
#: ``analysis.polytable._DOM_MAX_DEGREE``: above it the recursion's rounding
#: bound grows too fast to decide).
_SC_MAX_DEGREE = 16


def _count_inside(cv, exps, nd, R, crel):
    """Certified number of zeros in ``|w| < R`` of monic sparse polynomials.

    ``cv`` (m, t) the nonzero coefficients at descending ``exps``; ``R``
    (m,) > 0.  The box of ``p(R w)``: each coefficient ``c_j R^{e_j}`` with
    the half-width ``(gamma + (e_j + 4) u) |c_j R^{e_j}|`` (``gamma = 10
    (nd + 1) eps + crel``: the coefficients' own rounding bound with slack;
    ``(e_j + 4) u`` the rounding of the power and product).  Returns
    ``(count, ok)``: by the crossings of the delay ring
    (:func:`analysis.polyring._ring_count`, for ``z^e T + b``), by Rouche
    against the top part of a long delay line where that holds (first with
    the top part's root discs, :func:`analysis.polydelay._rouche_top_count`,
    then with its sampled modulus, :func:`_split_count`), else by the
    argument principle
    (:func:`analysis.popstab._unit_circle_count` on 4 times its base
    samples, then 32 times where it is not proved).  Up to degree
    ``_SC_MAX_DEGREE`` a Schur-Cohn count over the same box
    (:func:`analysis.polystab._schur_cohn_point`, the rounding of its
    recursion bounded) comes first: one call instead of that chain's
    several, which cost ~0.9 ms for the one near-double-root cell of the
    path/perfect map.
    """
    from .popstab import _unit_circle_count

    m = cv.shape[0]
    with np.errstate(all="ignore"):
        pw = [cv[:, col] * R ** int(e) for col, e in enumerate(exps)]
    bad = np.zeros(m, dtype=bool)
    for v in pw:
        bad |= ~np.isfinite(v)
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel

    def box(ix):  # the scaled coefficients and their box, rows ix only
        a = np.zeros((ix.size, nd + 1))
        for col, e in enumerate(exps):
            a[:, int(e)] = pw[col][ix]
        return a, (g + (np.arange(nd + 1) + 4) * _U) * np.abs(a) * (1.0 + 8.0 * _U)

    # the crossings of the ray (z^e T + b: one tail coefficient; its closed
    # form decides nearly every such row), then Rouche against the top part
    # with its roots' discs (no samples), then with a sampled lower bound of
    # |T| (_split_count), then the argument principle.  Each count that
    # decides a row is exact, so the order changes no count, only the work
    count = np.zeros(m, dtype=np.int64)
    ok = np.zeros(m, dtype=bool)
    rest = np.flatnonzero(~bad)
    if rest.size and nd <= _SC_MAX_DEGREE:  # low degree: Schur-Cohn over the box
        from . import polyradius as _pr  # as the routes call it (one name to refuse)

        with np.errstate(all="ignore"), _prof.stage("count: Schur-Cohn", rest.size):
            a, dev = box(rest)
            c2, ok2 = _pr._schur_cohn_point(np.ascontiguousarray(a.T),
                                            np.ascontiguousarray(dev.T), nd)
        count[rest], ok[rest] = c2, ok2
        rest = np.flatnonzero(~ok & ~bad)
    if rest.size and len(exps) >= 2 and int(exps[-1]) == 0:
        with np.errstate(all="ignore"), _prof.stage("count: crossings", rest.size):
            c2, ok2 = _ring_count(_take(cv, rest), exps, nd, R[rest], crel)
        count[rest], ok[rest] = c2, ok2
        rest = np.flatnonzero(~ok & ~bad)
    if rest.size:
        with np.errstate(all="ignore"), _prof.stage("count: Rouche discs", rest.size):
            c2, ok2 = _rouche_top_count(_take(cv, rest), exps, nd, R[rest], crel)
        count[rest], ok[rest] = c2, ok2
        rest = np.flatnonzero(~ok & ~bad)
    if not rest.size:
        return count, ok
    a, dev = box(rest)  # row k of a: cell rest[k]
    with _prof.stage("count: sampled Rouche", rest.size):
        c2, ok2 = _split_count(a, dev, exps, nd)
    count[rest], ok[rest] = c2, ok2
    K0 = 1 << max(3, int(math.ceil(math.log2(2 * (nd + 1)))))
    # the rest by the argument principle, in batches: the count's refinement
    # has a work limit per call (popstab._MAX_OPEN arcs a round), which a
    # large batch would hit
    for K, batch in ((4 * K0, _COUNT_BATCH), (32 * K0, _COUNT_BATCH // 8)):
        todo = np.flatnonzero(~ok[rest])
        for i in range(0, todo.size, batch):
            rt = todo[i:i + batch]
            with _prof.stage("count: FFT", rt.size):
                count[rest[rt]], ok[rest[rt]] = _unit_circle_count(a[rt], dev[rt], K)
    return count, ok


def _split_count(a, dev, exps, nd, K=64):
    r"""Zero count in the unit circle by Rouche against the top part.

    With the largest gap of the exponents below ``e = exps[i]`` (a long
    delay line), ``q(w) = w^e T(w) + B(w)``, ``T`` of degree ``nd - e <= 8``
    from the coefficients ``a[:, e:]``, ``B`` from ``a[:, :e]`` (ascending,
    box half-widths ``dev``).  On ``|w| = 1`` every ``B`` of the box has
    ``|B| <= sum_j (|a_j| + dev_j)``; every ``T`` of the box has ``|T| >=
    L``, ``L`` the smallest of ``K`` samples' moduli (one real FFT; the
    moduli are symmetric about the real axis) less half a sample spacing
    times ``sum_j j (|b_j| + dev_j)``, the samples' rounding (Higham's FFT
    bound with slack) and the box's spread ``sum_j dev_j``.  When the
    first bound is below ``L``, Rouche's theorem gives every polynomial of
    the box ``e`` plus the zeros of ``T`` inside, counted (with no zero on
    the circle) by :func:`analysis.popstab._unit_circle_count` over ``T``'s
    box.  Returns ``(count, ok)``; rows without such a gap are not ok.
    """
    from .popstab import _unit_circle_count

    m = a.shape[0]
    count = np.zeros(m, dtype=np.int64)
    ok = np.zeros(m, dtype=bool)
    exps = np.asarray(exps)
    if exps.size < 3 or m == 0:
        return count, ok
    i = int(np.argmax(exps[:-1] - exps[1:]))
    e = int(exps[i])
    dT = nd - e
    if not 1 <= dT <= 8 or e < 2 * dT:
        return count, ok
    b, db = a[:, e:], dev[:, e:]
    with np.errstate(all="ignore"):
        bound = (np.abs(a[:, :e]) + dev[:, :e]).sum(axis=1) * (1.0 + 1e-12)
        j = np.arange(dT + 1)
        Ab = np.abs(b)
        v = np.abs(np.fft.rfft(b, n=K, axis=1)).min(axis=1)
        L = (v - (np.pi / K) * ((Ab + db) @ j)
             - 10.0 * math.log2(K) * math.sqrt(K) * _U * Ab.sum(axis=1)
             - db.sum(axis=1)) * (1.0 - 1e-12)
        good = np.isfinite(bound) & np.isfinite(L) & (bound < L)
    idx = np.flatnonzero(good)
    if idx.size:
        c, okc = _unit_circle_count(b[idx], db[idx])
        count[idx] = e + c
        ok[idx] = okc
    return count, ok


def _far_bound(cv, exps, nd):
    """Twice Cauchy's bound of the roots' moduli, ``2 (1 + max_j |c_j|)``
    (m, 1), of monic rows (inf where the leading coefficient is not 1 or
    the bound is not finite: no start is then taken as lost)."""
    with np.errstate(all="ignore"):
        mx = np.zeros(cv.shape[0])
        for j in range(1, cv.shape[1]):  # column by column (a short axis; nan kept)
            np.maximum(mx, np.abs(cv[:, j]), out=mx)
        b = 2.0 * (1.0 + mx) * (1.0 + 1e-12)
        b[~np.isfinite(b) | (cv[:, 0] != 1.0)] = np.inf
    return b[:, None]


def _lost_starts(a_z, a_s, far, nd, left):
    r"""Starts of :func:`_polish` whose disc cannot be accepted: ``a_z`` the
    iterates' moduli before the step just taken, ``a_s`` the step's, ``far``
    (:func:`_far_bound`), ``left`` the steps still to come.

    Lost: the new iterate is not finite (``|z| - |step|`` is not; a
    non-finite iterate stays so), or ``|z'| >= |z| - |step|`` is so large
    that ``|z'| f^left >= far``.  For ``|z| >= 2 rho_max`` (``rho_max`` the
    roots' bound, ``far / 2``) every ``|z - r_i| >= |z| / 2`` and
    :math:`\mathrm{Re}\, z p'/p = \sum \mathrm{Re}\, 1/(1 - r_i/z) \ge
    nd / (1 + \rho_{max}/|z|)`, so Newton's step is at most ``1.5 |z| /
    nd`` and the next iterate at least ``(1 - 1.5/nd) |z|`` (``f = 1 - 2 /
    nd`` leaves room for the rounding of a step that has no cancellation
    there); the iterate then ends at least ``far = 2 rho_max`` from 0, a
    distance ``>= rho_max`` from every root, which no accepted disc (``2 e
    <= 1e-9 |z|``) allows."""
    f = max(0.0, 1.0 - 2.0 / nd) ** left
    low = a_z - a_s
    return ~np.isfinite(low) | (low * ((1.0 - 1e-12) * f) >= far)


def _direct_discs(z, cv, exps, nd, crel, tol=_RHO_TOL, rouche=None):
    """Newton inclusion radii about ``z`` (m, k) from ``p`` evaluated there
    (rounding bound ``gamma S``, ``gamma = 10 (nd + 1) eps + crel``); on the
    rows ``rouche`` (bool (m,): iterates Newton has converged to, its last
    step below ``_STEP_FINAL |z|``) where that disc is wider than the
    tolerance (``2 e > tol max(1, |z|)``: a near-double root, where ``|p'|``
    is small), the smaller of it and the Rouche disc (:func:`_rouche_discs`)."""
    p, dp = _p_and_dp(z, cv, exps)
    az = np.abs(z)
    S, dS = _p_and_dp(az, np.abs(cv), exps)
    gamma = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    den = np.abs(dp) - gamma * dS
    num = np.abs(p) + gamma * S
    e = nd * num / np.where(den > 0, den, np.nan) * (1.0 + 16.0 * _U)
    if rouche is None or not rouche.any():
        return e
    with np.errstate(invalid="ignore"):
        wide = ~(2.0 * e <= tol * np.maximum(1.0, az))
        wide = np.flatnonzero((wide & rouche.reshape(-1, 1)).ravel())
    if wide.size:
        ef, numf, denf, azf = (np.ravel(x) for x in (e, num, den, az))
        rows = wide // z.shape[1]
        ef[wide] = np.fmin(ef[wide], _rouche_discs(numf[wide], denf[wide], azf[wide],
                                                   np.abs(_take(cv, rows)), exps, crel))
        e = ef.reshape(z.shape)
    return e


def _rouche_discs(num, den, az, acv, exps, crel):
    r"""Radii ``r = 2 num / den`` of discs about ``z`` that hold exactly one
    root of every polynomial of the box, where Rouche's theorem against the
    linear part proves it (inf elsewhere).

    ``num = |p(z)| + gamma S`` bounds ``|p~(z)|`` and ``den = |p'(z)| - gamma
    S'`` is below ``|p~'(z)|`` for every member ``p~`` (the bounds of
    :func:`_direct_discs`).  On ``|w - z| = r``, ``p~(w) = p~(z) + p~'(z) (w
    - z) + R_2`` with ``|R_2| <= r^2 / 2 max |p~''|`` over the disc, and
    ``|p~''(u)| <= S_2(|z| + r) (1 + crel)`` (``S_2(x) = sum_j |c_j| e_j (e_j
    - 1) x^{e_j - 2}``, the member's coefficients within ``1 + crel``).  When
    ``num + r^2 / 2 S_2(|z| + r) (1 + crel) < den r`` (with ``1e-12``
    rounding room for these few operations and the real ``x^k``), ``p~``
    and ``p~'(z) (w - z)`` have the same number of zeros, one, inside the
    circle.  With ``r = 2 num / den`` that is ``r^2 S_2 (1 + crel) < 2 num``
    up to the slack: ``r`` is twice the Newton step's bound, against ``nd``
    times for the Newton inclusion disc, where ``z`` is close enough to a
    simple root (``|p''| r`` small against ``|p'|``).  The README rcm/human
    map's two near-double dominant pairs (separation 3.5e-4 and 6.6e-4)
    have Newton discs of 6.3e-10 and 1.2e-9 and Rouche discs ``2 / nd``
    of those."""
    with np.errstate(all="ignore"):
        r = 2.0 * num / den
        x = az + r
        S2 = np.zeros(az.shape)
        for col, ex in enumerate(exps):
            ex = int(ex)
            if ex >= 2:
                S2 += acv[:, col] * (ex * (ex - 1.0)) * x ** (ex - 2)
        lhs = (num + 0.5 * r * r * S2 * (1.0 + crel)) * (1.0 + 1e-12)
        good = (den > 0) & np.isfinite(r) & (r > 0) & (lhs < den * r * (1.0 - 1e-12))
        out = np.where(good, r * (1.0 + 1e-12), np.inf)
    if _prof._REC is not None:
        _prof.work("r", az.size * (8 + 5 * len(exps)), 8 + 5 * len(exps))
    return out


def _polish(cv, exps, nd, crel, z, tol=_RHO_TOL, steps=_STEPS, stop_at=_STEP_STOP,
            lost=True):
    """Newton from the starts ``z`` (m, C), each start on its own; returns
    ``(z, e)`` folded to ``Im z >= 0``, ``e`` the radius of an inclusion
    disc about ``z`` (inf where not finite).

    A start stops after a step of at most ``_STEP_STOP |z|`` (then, in the
    quadratic regime, the next would be below the rounding), or after
    ``steps`` steps.  Its disc: where it stopped so, the one about the new
    iterate from the step's own evaluation
    (:func:`analysis.polystab._step_disc`; no evaluation at the new
    iterate), when that is accepted (``2 e <= tol max(1, |z|)``) and the
    step's own terms in it are below the rounding's (``tight``: the iterate
    as close as the former stop leaves it); a start whose step disc is not
    so accepted goes on to the former stop (every step
    below ``_STEP_FINAL |z|``, ``stop_at``); the starts that did not stop
    so take the disc from ``p`` at their last iterate
    (:func:`_direct_discs`).  Either disc holds a root; what certifies is
    the disc, not the stop.

    A start also stops once it is lost (:func:`_lost_starts`: its iterate
    is not finite, or so far outside every root that it stays outside them
    for the steps left); its disc is not accepted however many steps it
    takes: ``e = inf``, and no other output depends on its value.  With
    ``lost=False`` that test is not made (a saving where starts are rarely
    lost, as from ``T``'s roots in the first pass of
    :func:`analysis.polydelay._delay_line_radius`: 55 of its 108 871
    start-steps on the README rcm/human map): such a start then runs its
    steps and takes the disc of the others, which by the same argument is
    not accepted either (a disc with ``2 e <= tol |z|`` holds a root, and
    no root lies near the iterate), so the accepted discs are the same.
    """
    m, C = z.shape
    if C != 1:  # every start on its own row
        zf, ef = _polish(np.repeat(cv, C, axis=0), exps, nd, crel, z.reshape(-1, 1), tol,
                         steps, lost=lost)
        return zf.reshape(m, C), ef.reshape(m, C)
    with np.errstate(all="ignore"):
        e = np.full(m, np.inf)
        gone = np.zeros(m, dtype=bool)  # lost starts
        hit = np.zeros(m, dtype=bool)  # stopped by a small step
        s_az, s_as, s_adp = np.empty(m), np.empty(m), np.empty(m)
        far = _far_bound(cv, exps, nd)[:, 0] if lost else None
        # the loop on 1-d arrays (numpy gathers and scatters (m, 1) arrays
        # by the slower multi-dimensional path)
        zf = z[:, 0].copy()
        live = np.arange(m)
        zl, cl, fl = zf, cv, far
        for it in range(steps):
            p, dp = _p_and_dp(zl, cl, exps)
            # step = p / dp, zn = zl - step written into p (a fresh array of
            # _p_and_dp: the same operations and values)
            step = np.divide(p, dp, out=p)
            a_s, a_z = np.abs(step), np.abs(zl)
            zn = np.subtract(zl, step, out=step)
            stop = a_s <= stop_at * a_z
            if lost:
                gone_l = _lost_starts(a_z, a_s, fl, nd, steps - 1 - it) & ~stop
                out = stop | gone_l
            else:
                out = stop
            if _prof._REC is not None:  # the step, its modulus, the tests
                _prof.work("c", 2 * zl.size, 2)
                _prof.work("f", 2 * zl.size, 2)
                _prof.work("r", (9 if lost else 3) * zl.size, 9 if lost else 3)
            if not out.any():
                zl = zn
                continue
            if live.size == m and stop.all():
                # every start stops at once, none removed before (live is
                # 0..m-1): the scatters below are plain copies
                hit[:] = True
                s_az, s_as, s_adp = a_z, a_s, np.abs(dp)
                zf = zn
                live = live[:0]
                break
            if live.size == m and not lost:
                # the first stops, none removed before (live is 0..m-1, hit
                # all False): the stopped starts' values written by mask (the
                # scatters below: the same values at the same places)
                np.copyto(hit, stop)
                np.copyto(s_az, a_z, where=stop)
                np.copyto(s_as, a_s, where=stop)
                np.copyto(s_adp, np.abs(dp), where=stop)
                np.copyto(zf, zn, where=stop)
            else:
                k = stop.nonzero()[0]
                if k.size:
                    ix = live.take(k)
                    hit[ix] = True
                    s_az[ix], s_as[ix], s_adp[ix] = a_z.take(k), a_s.take(k), np.abs(dp.take(k))
                if lost:
                    gone[live[gone_l]] = True
                    o = out.nonzero()[0]
                    zf[live.take(o)] = zn.take(o)
                else:
                    zf[ix] = zn.take(k)
            keep = (~out).nonzero()[0]
            live, zl, cl = live.take(keep), zn.take(keep), _take_cols(cl, keep)
            if lost:
                fl = fl[keep]
            if not live.size:
                break
        if live.size:
            zf[live] = zl
        z = zf[:, None]
        # the stopped starts' discs from their last step, where accepted
        h = np.flatnonzero(hit)
        if h.size:
            every = h.size == m  # (then the gathers by h are copies)
            ch = cv if every else _take_cols(cv, h)
            az, as_ = (s_az, s_as) if every else (s_az[h], s_as[h])
            S, dS = _p_and_dp(az, np.abs(ch), exps)
            eh = _step_disc(s_adp if every else s_adp[h], az, as_, S, dS, nd, crel, tight=True)
            good = 2.0 * eh <= tol * np.maximum(1.0, np.abs(zf if every else zf[h]))
            if every:
                np.copyto(e, eh, where=good)
                again = np.flatnonzero(~good)
            else:
                e[h[good]] = eh[good]
                again = h[~good]
            if again.size and stop_at > _STEP_FINAL:  # on to the former stop
                za, ea = _polish(_take_cols(cv, again), exps, nd, crel, z[again], tol, steps,
                                 _STEP_FINAL, lost)
                z[again] = za
                e[again] = np.where(np.isfinite(ea[:, 0]), ea[:, 0], -1.0)  # (not redone)
        # the others' (not lost) from p at their iterate
        rest = np.flatnonzero(~gone & ~np.isfinite(e))
        if rest.size:
            e[rest] = _direct_discs(z[rest], _take_cols(cv, rest), exps, nd, crel, tol,
                                    rouche=hit[rest])[:, 0]
        e[e < 0] = np.inf
    e[~np.isfinite(e) | ~np.isfinite(z[:, 0])] = np.inf
    if np.iscomplexobj(z):  # (real iterates: nothing to fold)
        z = np.where(z.imag < 0, z.conj(), z)
    return z, e[:, None]


def _order_desc(key):
    """Column order (m, C) sorting each row of ``key`` descending: for
    ``C <= 4`` by compare-exchanges on columns (ties keep the column order),
    else ``argsort``."""
    m, C = key.shape
    if C > 4:
        return np.argsort(-key, axis=1)
    k = [key[:, j] for j in range(C)]
    o = [np.full(m, j, dtype=np.int64) for j in range(C)]
    net = {1: (), 2: ((0, 1),), 3: ((0, 1), (1, 2), (0, 1)),
           4: ((0, 1), (2, 3), (0, 2), (1, 3), (1, 2))}[C]
    for i, j in net:
        sw = k[j] > k[i]
        k[i], k[j] = np.where(sw, k[j], k[i]), np.where(sw, k[i], k[j])
        o[i], o[j] = np.where(sw, o[j], o[i]), np.where(sw, o[i], o[j])
    return np.stack(o, axis=1)


def _kept_first(keep):
    """Column order (m, C) with each row's True columns first, both groups
    in column order (``argsort(~keep, kind="stable")``), by ranks for ``C
    <= 4``."""
    m, C = keep.shape
    if C > 4:
        return np.argsort(~keep, axis=1, kind="stable")
    nk = keep[:, 0].astype(np.int64)
    for j in range(1, C):
        nk += keep[:, j]
    order = np.empty((m, C), dtype=np.int64)
    rows = np.arange(m)
    before = np.zeros(m, dtype=np.int64)  # kept columns before j
    for j in range(C):
        kj = keep[:, j]
        order[rows, np.where(kj, before, nk + (j - before))] = j
        before += kj
    return order


def _cluster_radius(cv, exps, nd, crel, starts, tol=_RHO_TOL, details=False, tries=_TRIES,
                    steps=_STEPS, lost=True):
    """Certified spectral radius of cells from several warm starts each.

    Parameters
    ----------
    cv : ndarray (m, t)
        Nonzero coefficients of the monic polynomials at descending ``exps``.
    exps : ndarray of int (t,)
    nd : int
        Degree.
    crel : float
        Bound on the coefficients' relative error.
    starts : ndarray of complex (m, C)
        Warm starts (nan where none).
    tries : int
        Radii tried per cell (below the 1st, ..., ``tries``-th largest
        distinct candidate; at most :data:`_TRIES`).
    steps : int
        Newton steps at most per start (:func:`_polish`).
    lost : bool
        :func:`_polish`'s test of lost starts (off where the starts lie on
        or next to the roots: the same accepted discs, fewer operations).

    Returns
    -------
    rho : ndarray (m,)
        ``max |z|`` of the discs kept (nan where not accepted).
    z : ndarray of complex (m,)
        The dominant root's approximation (``Im >= 0``).
    ok : ndarray of bool (m,)
        Certified (see the module docstring): ``|rho - rho_true| <= tol
        max(1, rho) / 2``.
    R, q : ndarray (m,)
        With ``details``: the circle counted and the number of roots proved
        outside it (nan and 0 where not accepted).
    """
    m, C = starts.shape
    rho = np.full(m, np.nan)
    zt = np.full(m, np.nan + 0j)
    ok = np.zeros(m, dtype=bool)
    Rout = np.full(m, np.nan)
    qout = np.zeros(m, dtype=np.int64)
    if m == 0:
        return (rho, zt, ok, Rout, qout) if details else (rho, zt, ok)
    fin = np.isfinite(starts)
    anyf = fin[:, 0].copy()
    for j in range(1, C):  # fin.any(axis=1), column by column (a short axis)
        anyf |= fin[:, j]
    rows = np.flatnonzero(anyf)
    fin = fin[rows]
    # Newton on the finite starts only (one column per start)
    r_i, c_i = np.nonzero(fin)
    with _prof.stage("cluster polish", r_i.size):
        zf, ef = _polish(_take(cv, rows[r_i]), exps, nd, crel, starts[rows[r_i], c_i][:, None],
                         tol, steps, lost=lost)
    z = np.zeros(fin.shape, dtype=complex)
    e = np.full(fin.shape, np.inf)
    z[r_i, c_i], e[r_i, c_i] = zf[:, 0], ef[:, 0]
    with np.errstate(invalid="ignore"):
        az = np.abs(z)
        conv = np.isfinite(e) & (2.0 * e <= tol * np.maximum(1.0, az))
    # sort by modulus, unconverged last; drop discs overlapping a kept one
    key = np.where(conv, az, -np.inf)
    order = _order_desc(key)
    keep = np.take_along_axis(conv, order, axis=1)
    # the columns past the most converged starts of any row hold no disc
    # (they sort last, unconverged, and are never kept): left out
    nconv = keep[:, 0].astype(np.int64)
    for j in range(1, C):
        nconv += keep[:, j]
    cmax = max(1, int(nconv.max(initial=0)))
    if cmax < C:
        order, keep = order[:, :cmax], keep[:, :cmax]
        C = cmax
    z = np.take_along_axis(z, order, axis=1)
    e = np.take_along_axis(e, order, axis=1)
    az = np.take_along_axis(az, order, axis=1)
    # the overlap test column by column, on contiguous columns (the same
    # operations as on the (m, C) arrays); an unconverged start may be
    # non-finite (inf - inf): its columns are masked by ``kT`` either way
    zT, eT, kT = z.T.copy(), e.T.copy(), keep.T.copy()
    with np.errstate(invalid="ignore"):
        for i in range(1, C):
            ki = kT[i]
            if not ki.any():
                continue
            for j in range(i):
                over = kT[j] & (np.abs(zT[i] - zT[j]) <= (eT[i] + eT[j]) * (1.0 + 1e-12))
                ki &= ~over
    keep = kT.T
    # compact the kept discs to the front (the columns the tries read)
    nk = keep[:, 0].astype(np.int64)
    for j in range(1, C):
        nk += keep[:, j]
    order = _kept_first(keep)[:, :min(C, tries + 1)]
    z = np.take_along_axis(z, order, axis=1)
    e = np.take_along_axis(e, order, axis=1)
    az = np.take_along_axis(az, order, axis=1)
    keep = np.take_along_axis(keep, order, axis=1)
    k = np.where(z.imag > e, 2, 1)
    with np.errstate(invalid="ignore"):
        inner = az - e  # the discs' nearest approach to 0
        outer = az + e
    done = np.zeros(rows.size, dtype=bool)
    # the first radius on every row, then the others at once on the rows
    # left (one count call; per row the first that holds, as one by one)
    T = min(tries, C)
    for group in ((1,), tuple(range(2, T + 1))):
        parts = []
        for t in group:
            todo = np.flatnonzero(~done & (nk >= t))
            if not todo.size:
                break
            lo_t = inner[todo, 0] if t == 1 else inner[todo, :t].min(axis=1)
            if t < C:
                nxt = np.where(keep[todo, t], outer[todo, t], -np.inf)
            else:
                nxt = np.full(todo.size, -np.inf)
            R = np.where(np.isfinite(nxt), 0.5 * (lo_t + nxt), 0.98 * lo_t)
            good = (R > 0) & (R < lo_t) & (R > np.maximum(nxt, 0.0))
            todo, R = todo[good], R[good]
            if todo.size:
                parts.append((todo, R, k[todo, :t].sum(axis=1)))
        if not parts:
            continue
        todo, R, q = (np.concatenate(a) for a in zip(*parts))
        count, okc = _count_inside(_take(cv, rows[todo]), exps, nd, R, crel)
        ai = np.flatnonzero(okc & (count == nd - q))
        sel, first = np.unique(todo[ai], return_index=True)  # the first t of a row
        ai = ai[first]
        done[sel] = True
        rho[rows[sel]] = az[sel, 0]
        zt[rows[sel]] = z[sel, 0]
        Rout[rows[sel]] = R[ai]
        qout[rows[sel]] = q[ai]
    ok[rows[done]] = True
    return (rho, zt, ok, Rout, qout) if details else (rho, zt, ok)


def node_starts(roots, n=NODE_STARTS):
    """The ``n`` outermost roots (``Im >= 0``) of each row of ``roots``."""
    r = np.where(roots.imag < 0, np.nan, roots)
    key = np.where(np.isfinite(r), np.abs(r), -np.inf)
    idx = np.argsort(-key, axis=1)[:, :n]
    out = np.take_along_axis(r, idx, axis=1)
    return out


def top_starts(cv, exps, nd, max_degree=8):
    """Roots (``Im >= 0``, nan elsewhere) of the top part of sparse polynomials.

    With the largest gap of the exponents between ``exps[i]`` and
    ``exps[i + 1]``, the top part is ``sum_{j <= i} c_j z^{e_j - e_i}``,
    of degree ``nd - e_i``: for a long delay line (``z^45 (z^2 + c_1 z +
    c_2) + c_0``) its roots approximate the roots outside the ring of the
    delay's roots (the upper edge of the Newton polygon).  Warm starts only
    (nothing is concluded from them); ``(m, 0)`` when the top part's degree
    is not in ``[1, max_degree]``.
    """
    from .polystab import _companion_roots

    exps = np.asarray(exps)
    if exps.size < 2:
        return np.zeros((cv.shape[0], 0), dtype=complex)
    i = int(np.argmax(exps[:-1] - exps[1:]))
    deg = int(nd - exps[i])
    if not 1 <= deg <= max_degree:
        return np.zeros((cv.shape[0], 0), dtype=complex)
    cols = (nd - exps[: i + 1]).astype(np.int64)
    with np.errstate(all="ignore"):
        good = np.all(np.isfinite(cv[:, : i + 1]), axis=1)
        r = np.full((cv.shape[0], deg), np.nan + 0j)
        if good.any() and deg <= 2:  # closed form (analysis.polydelay)
            from .polydelay import _top_roots

            tc = np.zeros((int(good.sum()), deg + 1))
            tc[:, cols] = _take(cv, good)[:, : i + 1]
            r[good] = _top_roots(tc, deg)
        elif good.any():
            r[good] = _companion_roots(cv[good, : i + 1], cols, deg)
    return np.where(r.imag < 0, np.nan, r)


def pair_starts(z, rel=(1e-3, 1e-5)):
    """Warm starts about ``z`` for both roots of a near-double pair: ``z``,
    ``z (1 +- r)`` and ``z +- i r |z|`` for ``r`` in ``rel``, shape (m, ...)."""
    z = np.asarray(z, dtype=complex)
    out = [z]
    for r in rel:
        out += [z * (1.0 + r), z * (1.0 - r), z + 1j * r * np.abs(z)]
    return np.stack(out, axis=1)


def grid_neighbours(zdom, shape, pos):
    """Certified dominant roots of the 4 grid neighbours of flat ``pos``
    (nan where the neighbour is off the grid or undecided), shape (m, 4)."""
    ny, nx = shape[0], int(np.prod(shape[1:]))
    i, j = np.divmod(pos, nx)
    out = np.full((pos.size, 4), np.nan + 0j)
    for c, (di, dj) in enumerate(((-1, 0), (1, 0), (0, -1), (0, 1))):
        ii, jj = i + di, j + dj
        inside = (ii >= 0) & (ii < ny) & (jj >= 0) & (jj < nx)
        out[inside, c] = zdom[ii[inside] * nx + jj[inside]]
    return out
