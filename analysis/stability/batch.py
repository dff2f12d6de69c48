"""Stable ``k_d`` sets of many designs at once: :func:`stable_kd_intervals_batch`.

Batched plants, one D-decomposition for a family that shares ``A0`` and the
direction of ``u v'`` (:func:`_family_factor`), the m x m loops of coupled
fixtures, and the bisection baseline of the benchmark.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .._common import (_STRUCTURE_RTOL, _affine_rank_one, _circle_crossings, _g_from_kd,
                       _kd_from_g, _spectral_radius)
from .intervals import stable_kd_intervals
from .keywords import _ARRAY_KEYWORDS, _TOL, _design, _plant
from .results import StabilityWarning

__all__ = ["StableKdBatch", "stable_kd_intervals_batch"]


@dataclass(frozen=True)
class StableKdBatch:
    """Stable ``k_d`` sets at many parameter points.

    Attributes
    ----------
    shape : tuple
        Broadcast shape of the array keywords.
    intervals : ndarray of object, shape ``shape``
        Each entry a tuple of open pieces ``(lo, hi)`` of ``[0, 1)``.
    method : str
        ``"d-decomposition"`` (batched); for a coupled fixture ``"per point,
        m x m loop (analysis.coupled): ..."`` with the per-point methods (its
        loop has no rank-one pencil: every point is redone, ``fallback``).
    tolerance : float
        1e-9 in ``k_d``: every finite boundary ``b`` is checked by
        eigenvalues, spectral radius < 1 at ``b -/+ tolerance/2`` inside and
        > 1 outside.
    n_fallback : int
        Points that failed a batched check and were redone one by one with
        :func:`stable_kd_intervals`.
    closed_at_zero : ndarray of bool, shape ``shape``, or None
        Where the first piece is ``[0, hi)``: the loop is stable at
        ``k_d = 0`` (eigenvalues), as :attr:`StableSet.closed`.
    certified : ndarray of bool, shape ``shape``, or None
        True where every batched check passed; at a point redone by
        :func:`stable_kd_intervals`, that result's
        :attr:`StableSet.certified` (False: its spot check found an unstable
        point inside a piece).
    fallback : ndarray of bool, shape ``shape``, or None
        The points redone one by one (``n_fallback`` of them).
    """

    shape: tuple
    intervals: np.ndarray
    method: str
    tolerance: float
    n_fallback: int = 0
    closed_at_zero: np.ndarray | None = None
    certified: np.ndarray | None = None
    fallback: np.ndarray | None = None

    def upper_limit(self, k_d):
        """Upper end of the piece containing ``k_d`` at each point (nan if unstable).

        ``k_d = 0`` belongs to a piece ``[0, hi)`` where :attr:`closed_at_zero`.
        """
        out = np.full(self.shape, np.nan)
        for i in np.ndindex(*self.shape):
            for lo, hi in self.intervals[i]:
                at0 = (k_d == 0.0 == lo and self.closed_at_zero is not None
                       and bool(self.closed_at_zero[i]))
                if lo < k_d < hi or at0:
                    out[i] = hi
        return out


def _batch_arrays(task, user, params):
    design = _design(task, user, params, func="stable_kd_intervals_batch",
                     exclude=("k_d",))
    arrays = {k: np.asarray(design[k], dtype=float) for k in _ARRAY_KEYWORDS
              if k in design}
    shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    flat = {k: np.broadcast_to(a, shape).reshape(-1) for k, a in arrays.items()}
    scalars = {k: v for k, v in design.items() if k not in arrays}
    return shape, flat, scalars


def _batch_rho(task, user, scalars, arr, pts, kds):
    """Spectral radius of the plant at points ``pts`` and gains ``kds``."""
    if pts.size == 0:
        return np.zeros(0)
    return _spectral_radius(_plant(task, user, scalars, k_d=kds,
                                   **{k: a[pts] for k, a in arr.items()}).A)


def _family_factor(A0, u, v, rtol=1e-10):
    """``beta`` with ``u_i v_i' = beta_i u_0 v_0'`` and ``A0_i = A0_0``, or None.

    Points of a batch that differ only by a positive factor on the fixture
    loop gain (a force or ``error_scale`` sweep on the path, say) share the
    loop's shape and so its crossing frequencies; their crossing gains are
    those of the first point divided by ``beta_i``.  Checked to ``rtol``
    (Frobenius norms of the rank-one terms and of ``A0``); None when any
    point is not such a multiple.
    """
    if A0.shape[0] < 2:
        return None
    scale = max(1.0, float(np.abs(A0[0]).max()))
    if np.abs(A0 - A0[:1]).max() > rtol * scale:
        return None
    uu = np.einsum("bi,i->b", u, u[0])
    vv = np.einsum("bi,i->b", v, v[0])
    n0 = float(u[0] @ u[0]) * float(v[0] @ v[0])
    if not n0 > 0:
        return None
    beta = uu * vv / n0
    M = np.einsum("bi,bj->bij", u, v)
    resid = np.linalg.norm((M - beta[:, None, None] * M[:1]).reshape(len(M), -1),
                           axis=1)
    size = np.linalg.norm(M.reshape(len(M), -1), axis=1)
    if not (np.all(beta > 0) and np.all(resid <= rtol * size)):
        return None
    return beta


def _batch_pieces(task, user, scalars, arr, b, idx, kd_c):
    """Stable pieces of ``b`` points from their crossings (vectorised).

    Returns flat arrays ``(point, lo, hi)`` of the pieces, sorted.
    """
    order = np.lexsort((kd_c, idx))
    idx, kd_c = idx[order], kd_c[order]
    keep = np.ones(idx.size, dtype=bool)
    keep[1:] = ~((idx[1:] == idx[:-1]) & (kd_c[1:] - kd_c[:-1] <= 1e-15))
    idx, kd_c = idx[keep], kd_c[keep]
    counts = np.bincount(idx, minlength=b)
    # edges per point: 0, breaks..., 1 -> flat array with point labels
    n_edges = counts + 2
    first = np.concatenate([[0], np.cumsum(n_edges)[:-1]])
    E = np.empty(int(n_edges.sum()))
    P = np.repeat(np.arange(b), n_edges)
    is_end = np.zeros(E.size, dtype=bool)
    is_end[first] = True
    is_end[first + n_edges - 1] = True
    E[first] = 0.0
    E[first + n_edges - 1] = 1.0
    E[~is_end] = kd_c
    # sub-intervals: consecutive edges of the same point
    sub = np.nonzero(P[:-1] == P[1:])[0]
    left, right, sp = E[sub], E[sub + 1], P[sub]
    stable = _batch_rho(task, user, scalars, arr, sp, 0.5 * (left + right)) < 1.0
    # a sub-interval continues the previous one if both are stable, they
    # belong to the same point and the shared breakpoint is clearly stable
    # (a spurious candidate); a root touching the circle keeps the split
    cont = np.zeros(sub.size, dtype=bool)
    cand = np.nonzero(stable[1:] & stable[:-1] & (sp[1:] == sp[:-1]))[0] + 1
    if cand.size:
        rb = _batch_rho(task, user, scalars, arr, sp[cand], left[cand])
        cont[cand[rb < 1.0 - 1e-6]] = True
    starts = np.nonzero(stable & ~cont)[0]
    # run end: last index j >= start with stable and (j == start or cont[j])
    nxt = np.ones(sub.size, dtype=bool)
    nxt[:-1] = ~cont[1:]
    ends_all = np.nonzero(stable & nxt)[0]
    ends = ends_all[np.searchsorted(ends_all, starts)]
    return sp[starts], left[starts], right[ends]


def stable_kd_intervals_batch(task, user, *, chunk=512, **params):
    """Stable ``k_d`` sets at many parameter points, batched in numpy.

    The batched D-decomposition of :func:`stable_kd_intervals`: one batched
    pencil eigenvalue problem for the crossing frequencies of all points,
    batched Newton polishing, the affine rank-one structure checked at every
    point, and batched eigenvalue confirmations (each candidate piece at its
    midpoint, each finite boundary ``b`` at ``b -/+ tolerance/2``).  A
    point that fails a check is redone with :func:`stable_kd_intervals`.

    When every point of a chunk has the same open-loop matrix and a
    rank-one term that is a positive multiple ``beta_i`` of the first
    point's (a force or error-scale sweep on the path, checked to 1e-10,
    :func:`_family_factor`), point ``i``'s closed loop at gain ``g`` is the
    first point's at ``beta_i g``: the crossing frequencies and the
    stability of each sub-interval between crossings are computed once,
    and only each point's own boundaries are confirmed by eigenvalues.

    Parameters
    ----------
    task, user : str
        As for :func:`stable_kd_intervals`.
    chunk : int, optional
        Points per batched numpy call (an integer >= 1; bounds the memory).
    **params
        Keywords of :func:`symbolic.closed_loop` except ``k_d``; ``c``,
        ``c_tau``, ``force``, ``human_gain``, ``error_scale`` may be arrays
        (broadcast together), timing keywords are scalars.  Defaults from
        :func:`models.params.paper_design`.

    Returns
    -------
    StableKdBatch

    Examples
    --------
    >>> import numpy as np
    >>> b = stable_kd_intervals_batch("path", "perfect", force=np.array([1.0, 2.0]))
    >>> [[round(hi, 6) for lo, hi in p] for p in b.intervals]
    [[0.321785], [0.191743]]
    """
    from models._checks import check_int

    chunk = check_int(chunk, "chunk", 1)
    shape, flat, scalars = _batch_arrays(task, user, params)
    B = int(np.prod(shape)) if shape else 1
    from ..coupled import is_coupled

    if is_coupled(task, user):  # no rank-one pencil: each point's m x m set
        return _coupled_batch(task, user, shape, flat, scalars, B)
    out = [None] * B
    cert = np.ones(B, dtype=bool)
    redone = np.zeros(B, dtype=bool)
    kd_s = np.array([0.0, 0.5, 0.2, 0.75])
    g_s = _g_from_kd(kd_s)
    n_fallback = 0
    for start in range(0, B, chunk):
        stop = min(start + chunk, B)
        b = stop - start
        arr = {k: a[start:stop] for k, a in flat.items()}
        pa = _plant(task, user, scalars, k_d=kd_s,
                    **{k: a[:, None] for k, a in arr.items()})
        A = np.broadcast_to(pa.A, (b,) + pa.A.shape[-3:])
        A0, u, v, aerr, rerr = _affine_rank_one(A, g_s)
        bad = ~((aerr < _STRUCTURE_RTOL) & (rerr < _STRUCTURE_RTOL))
        beta = _family_factor(A0, u, v)
        if beta is not None:
            # Every point's closed loop is A0 + (g beta_i) M_0: the first
            # point's at the gain g beta_i.  Its D-decomposition and the
            # stability of each sub-interval between consecutive crossings
            # (constant there) serve the chunk; the pieces scale by 1/beta_i
            # in g.  Each point's own boundaries are still confirmed below.
            idx0, _, gam0, _ = _circle_crossings(A0[:1], u[:1], v[:1])
            kd0 = _kd_from_g(np.where(np.isfinite(gam0) & (gam0 > 0), gam0, 0.0))
            sel0 = (kd0 > 0) & (kd0 < 1)
            p1, lo1, hi1 = _batch_pieces(task, user, scalars,
                                         {k: a[:1] for k, a in arr.items()}, 1,
                                         idx0[sel0], kd0[sel0])
            del p1
            pp = np.repeat(np.arange(b), lo1.size)
            plo = _kd_from_g(_g_from_kd(lo1)[None, :] / beta[:, None]).reshape(-1)
            phi = _kd_from_g(_g_from_kd(hi1)[None, :] / beta[:, None]).reshape(-1)
        else:
            idx, _, gam, _ = _circle_crossings(A0, u, v)
            kd_c = _kd_from_g(np.where(np.isfinite(gam) & (gam > 0), gam, 0.0))
            sel = (kd_c > 0) & (kd_c < 1)
            pp, plo, phi = _batch_pieces(task, user, scalars, arr, b, idx[sel],
                                         kd_c[sel])
        # boundary confirmation: rho < 1 just inside, > 1 just outside
        h = 0.5 * _TOL
        lo_chk = plo > 0.0
        hi_chk = phi < 1.0
        c_pt = np.concatenate([pp[lo_chk], pp[lo_chk], pp[hi_chk], pp[hi_chk]])
        c_kd = np.concatenate([plo[lo_chk] + h, plo[lo_chk] - h,
                               phi[hi_chk] - h, phi[hi_chk] + h])
        c_in = np.concatenate([np.ones(lo_chk.sum(), bool), np.zeros(lo_chk.sum(), bool),
                               np.ones(hi_chk.sum(), bool), np.zeros(hi_chk.sum(), bool)])
        rc = _batch_rho(task, user, scalars, arr, c_pt, c_kd)
        wrong = np.where(c_in, rc >= 1.0, rc <= 1.0)
        failed = bad.copy()
        failed[c_pt[wrong]] = True
        groups = [[] for _ in range(b)]
        for p, lo, hi in zip(pp.tolist(), plo.tolist(), phi.tolist()):
            groups[p].append((lo, hi))
        for p in range(b):
            if failed[p]:
                n_fallback += 1
                one = _point_set(task, user, scalars, arr, p)
                out[start + p] = one.intervals
                cert[start + p] = bool(one.certified)
                redone[start + p] = True
            else:
                out[start + p] = tuple(groups[p])
    res = np.empty(B, dtype=object)
    for i in range(B):
        res[i] = out[i]
    # k_d = 0 belongs to the first piece where the loop is stable there
    closed0 = np.zeros(B, dtype=bool)
    starts0 = np.array([bool(out[i]) and out[i][0][0] == 0.0 for i in range(B)])
    for start in range(0, B, chunk):
        sel = np.nonzero(starts0[start:start + chunk])[0] + start
        if sel.size:
            pts = sel - start
            arr = {k: a[start:start + chunk] for k, a in flat.items()}
            closed0[sel] = _batch_rho(task, user, scalars, arr, pts,
                                      np.zeros(sel.size)) < 1.0
    return StableKdBatch(shape=tuple(shape), intervals=res.reshape(shape),
                         method="d-decomposition", tolerance=_TOL,
                         n_fallback=n_fallback, closed_at_zero=closed0.reshape(shape),
                         certified=cert.reshape(shape), fallback=redone.reshape(shape))


def _point_set(task, user, scalars, arrays, p):
    """:func:`stable_kd_intervals` at point ``p`` of the batch (the
    ``scalars`` and element ``p`` of each of the ``arrays``), its warnings
    silenced (the batch reports the point's ``certified``)."""
    kw = dict(scalars)
    kw.update({k: float(a[p]) for k, a in arrays.items()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        return stable_kd_intervals(task, user, **kw)


def _coupled_batch(task, user, shape, flat, scalars, B):
    """:func:`stable_kd_intervals_batch` of a coupled fixture: every point by
    :func:`analysis.coupled.coupled_kd_intervals` (the ``m x m`` loop has no
    rank-one pencil to batch); ``method`` names the per-point methods."""
    out = np.empty(B, dtype=object)
    cert = np.zeros(B, dtype=bool)
    closed0 = np.zeros(B, dtype=bool)
    methods = set()
    for p in range(B):
        one = _point_set(task, user, scalars, flat, p)
        out[p] = one.intervals
        cert[p] = bool(one.certified)
        closed0[p] = bool(one.intervals and one.intervals[0][0] == 0.0 and one.closed
                          and one.closed[0][0])
        methods.add(one.method)
    return StableKdBatch(shape=tuple(shape), intervals=out.reshape(shape),
                         method="per point, m x m loop (analysis.coupled): "
                         + ", ".join(sorted(methods)),
                         tolerance=_TOL, n_fallback=B, closed_at_zero=closed0.reshape(shape),
                         certified=cert.reshape(shape),
                         fallback=np.ones(B, dtype=bool).reshape(shape))


def _kd_bisection_baseline(task, user, *, tolerance=_TOL, k_start=1e-3, **params):
    """Baseline for benchmarks: bisection on per-point python-control poles.

    For each parameter point, the upper end of the stable piece containing
    ``k_start`` by bisection to ``tolerance`` in ``k_d``, each step building
    :func:`symbolic.closed_loop` and calling ``.poles()``.  Finds one
    boundary per point (it cannot see other pieces).

    Returns
    -------
    ndarray
        Upper ends (nan where ``k_start`` is unstable, 1.0 where stable up
        to ``1 - tolerance``), of the broadcast shape.
    """
    import symbolic

    shape, flat, scalars = _batch_arrays(task, user, params)
    B = int(np.prod(shape)) if shape else 1
    out = np.empty(B)

    def stable(kw, k):
        return np.max(np.abs(symbolic.closed_loop(task, user, k_d=k, **kw).poles())) < 1.0

    for p in range(B):
        kw = dict(scalars)
        kw.update({k: float(a[p]) for k, a in flat.items()})
        if not stable(kw, k_start):
            out[p] = np.nan
            continue
        lo, hi = k_start, 1.0 - tolerance
        if stable(kw, hi):
            out[p] = 1.0
            continue
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            if stable(kw, mid):
                lo = mid
            else:
                hi = mid
        out[p] = 0.5 * (lo + hi)
    return out.reshape(shape)
