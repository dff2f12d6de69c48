"""A gain map's exact stability boundary: the stable pieces in ``y`` at every
``x`` value from :mod:`analysis.stability` (one set mapped exactly over a
force / k_d map, one batched D-decomposition over the columns, or one stable
set per column).

Part of :mod:`analysis.gainmap`, which calls :func:`_boundary`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .map_axes import _BOUNDARY_AXES, _at_axis_value, _timing_counts
from .spectral import _plant_arrays, _resolve, loop_spectral_radius

__all__ = []


def _kd_to_g(k):
    return math.inf if k >= 1.0 else k / (1.0 - k)


def _g_to_kd(g):
    return 1.0 if math.isinf(g) else g / (1.0 + g)


def _through_loop_gain(task, user, params):
    """True when force and k_d enter the plant only through ``a``.

    The canonical model has ``a = c (1 - c_tau) F s k_d / (1 - k_d)``; this
    is *checked* on the plant: the closed-loop matrices at ``(F, g)`` and
    ``(2F, g/2)`` must agree to 1e-10 (relative).
    """
    p = {k: v for k, v in params.items() if k not in ("force", "k_d")}
    F = float(params["force"])
    g = 1.0
    A1 = _plant_arrays(task, user, force=F, k_d=_g_to_kd(g), **p).A
    A2 = _plant_arrays(task, user, force=2.0 * F, k_d=_g_to_kd(g / 2.0), **p).A
    return bool(np.allclose(A1, A2, rtol=1e-10, atol=1e-12 * np.abs(A1).max()))


def _scaled_pieces(pieces, factor, kind):
    """Map stable pieces of the reference to another column.

    ``kind="k_d"``: pieces in k_d at force F0 -> at force F, ``g' = g F0/F``
    (``factor = F0/F``).  ``kind="force"``: pieces in force at ``k_d = k0``
    -> at ``k_d = k``, ``F' = F g(k0)/g(k)`` (``factor = g(k0)/g(k)``).
    Both maps are increasing, so pieces stay pieces.
    """
    out = []
    for lo, hi in pieces:
        if kind == "k_d":
            lo2 = _g_to_kd(_kd_to_g(lo) * factor)
            hi2 = _g_to_kd(_kd_to_g(hi) * factor)
        else:
            lo2, hi2 = lo * factor, hi * factor
        out.append((float(lo2), float(hi2)))
    return tuple(out)


def _boundary_fast(task, user, x_name, y_name, xs, params):
    """Boundary of a force / k_d map from one exact stable set.

    The loop depends on force and k_d only through ``a`` (checked), so the
    stable k_d set at any force follows from the set at the nominal force
    by ``g -> g F0 / F`` (and the force set at any k_d from the one at a
    nominal k_d by ``F -> F g(k0)/g(k)``): exact maps of exact sets.
    """
    from analysis import stability

    base = {k: v for k, v in params.items() if k not in ("force", "k_d")}
    if y_name == "k_d":
        F0 = float(params["force"])
        ref = stability.stable_kd_intervals(task, user, force=F0, **base)
        cols = [(float(xv), _scaled_pieces(ref.intervals, F0 / float(xv), "k_d"))
                for xv in xs]
        # k_d = 0 does not depend on the force (a = 0): its closedness carries over
        closed = tuple(tuple(ref.to_dict()["closed"]) for _ in xs)
        how = f"stable k_d set at force {F0:g}"
    else:
        k0 = float(params["k_d"]) if 0.0 < float(params["k_d"]) < 1.0 else 0.5
        ref = stability.stable_intervals("force", task, user, k_d=k0, **base)
        g0 = _kd_to_g(k0)
        rho0, _ = loop_spectral_radius(task, user, method="eigvals", k_d=0.0,
                                       force=float(params["force"]), **base)
        at_zero = ((0.0, math.inf),) if float(rho0) < 1.0 else ()
        cols = [(float(xv), at_zero if xv == 0.0 else
                 _scaled_pieces(ref.intervals, g0 / _kd_to_g(float(xv)), "force"))
                for xv in xs]
        closed = tuple(tuple((False, False) for _ in pcs) for _, pcs in cols)
        how = f"stable force set at k_d {k0:g}"
    method = (f"{ref.method} (tolerance {ref.tolerance:g}) of the {how} "
              f"(analysis.stability), mapped exactly to every column: the plant "
              f"depends on force and k_d only through a = c (1 - c_tau) F s "
              f"k_d/(1 - k_d) (checked)")
    return tuple(cols), method, closed


#: x axes whose k_d boundary :func:`analysis.stability.stable_kd_intervals_batch`
#: computes for all columns at once (its array keywords).
_BATCH_X = ("c", "c_tau", "force", "human_gain", "error_scale")


def _cells_disagree(pieces, closed, ys, rho_col, tol):
    """True when a cell of one column, farther than ``2 tol`` from every
    piece end, is stable (``rho < 1``) outside the pieces or unstable inside."""
    inside = np.zeros(ys.size, dtype=bool)
    near = np.zeros(ys.size, dtype=bool)
    for (lo, hi), (c_lo, c_hi) in zip(pieces, closed):
        inside |= (((ys > lo) | (c_lo & (ys == lo)))
                   & ((ys < hi) | (c_hi & (ys == hi))))
        near |= (np.abs(ys - lo) <= 2 * tol) | (np.abs(ys - hi) <= 2 * tol)
    stable = rho_col < 1.0
    return bool(np.any((inside != stable) & ~near & np.isfinite(rho_col)))


def _boundary_batch(task, user, x_name, xs, ys, params, rho):
    """Stable k_d pieces of every column by one batched D-decomposition.

    :func:`analysis.stability.stable_kd_intervals_batch` over the x values
    (its per-point checks; a point failing one is redone by
    :func:`analysis.stability.stable_kd_intervals`).  Defence in depth, in
    place of the one-by-one route's seven-point spot check: every column's
    pieces are compared with the map's own cells (``rho``, shape ``(ny,
    nx)``), and a column where a cell farther than 2e-9 from every end
    disagrees is redone one by one, so a column is either batched and
    consistent with its 200 cells or the one-by-one result.
    """
    from analysis import stability

    p = {k: v for k, v in params.items() if k not in (x_name, "k_d")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stability.StabilityWarning)
        b = stability.stable_kd_intervals_batch(task, user,
                                                **{x_name: np.asarray(xs, float)}, **p)
    out, closed = [], []
    n_redo, n_uncert = 0, 0
    for j, xv in enumerate(xs):
        pieces = tuple((float(lo), float(hi)) for lo, hi in b.intervals[j])
        ends = tuple((bool(lo == 0.0 and b.closed_at_zero[j]), False) for lo, _ in pieces)
        ok = bool(b.certified[j])
        if _cells_disagree(pieces, ends, ys, rho[:, j], b.tolerance):
            n_redo += 1
            q = dict(p)
            q[x_name] = float(xv)
            res = stability.stable_kd_intervals(task, user, **q)
            pieces, ends = _pieces_over(res, float(ys[-1]))
            ok = bool(res.certified)
        n_uncert += not ok
        out.append((float(xv), pieces))
        closed.append(ends)
    method = (f"{b.method} (tolerance {b.tolerance:g}"
              + (f", NOT certified at {n_uncert} of {len(xs)} columns" if n_uncert else "")
              + f"), analysis.stability, batched over the {len(xs)} columns "
              f"(stable_kd_intervals_batch; {b.n_fallback} redone one by one by its "
              f"checks, {n_redo} because a cell disagreed)")
    return tuple(out), method, tuple(closed)


def _boundary(task, user, x_name, y_name, xs, ys, params, rho=None):
    """Exact stable pieces in ``y`` at every ``x``; (tuple, method str).

    ``rho`` (the map's cells, shape ``(ny, nx)``) enables the batched k_d
    route (:func:`_boundary_batch`) for the x axes in :data:`_BATCH_X`.
    """
    from analysis import robust, stability

    if y_name not in _BOUNDARY_AXES:
        return (), (f"not available: analysis.stability does not scan {y_name}"
                    + (" (delays held in whole ticks)" if y_name == "servo_period"
                       else "")), ()
    if {x_name, y_name} == {"force", "k_d"} and _through_loop_gain(task, user, params):
        return _boundary_fast(task, user, x_name, y_name, xs, params)
    from .coupled import is_coupled

    if (y_name == "k_d" and x_name in _BATCH_X and rho is not None
            and not robust.is_box(params) and not is_coupled(task, user)):
        return _boundary_batch(task, user, x_name, xs, ys, params, rho)
    st0 = _timing_counts(params)
    out, method, closed, n_uncertified = [], "", [], 0
    for xv in xs:
        p = dict(params)
        p.pop(y_name, None)
        _at_axis_value(p, x_name, xv, st0)
        if y_name == "k_d":
            res = stability.stable_kd_intervals(task, user, **p)
        elif y_name in ("servo_delay", "sensor_latency", "human_delay"):
            res = stability.stable_intervals(y_name, task, user,
                                             bounds=(float(ys[0]), float(ys[-1])), **p)
        else:
            res = stability.stable_intervals(y_name, task, user, **p)
            if res.searched is not None and res.period is None and ys[-1] > res.searched[1]:
                # a finite searched range below the map's top: search the map's range
                res = stability.stable_intervals(
                    y_name, task, user, bounds=(res.searched[0], float(ys[-1])), **p)
        pieces, ends = _pieces_over(res, float(ys[-1]))
        out.append((float(xv), pieces))
        closed.append(ends)
        n_uncertified += not res.certified
        # NOT certified when any column's set is not (audit9: was the last one's)
        method = (f"{res.method} (tolerance {res.tolerance:g}"
                  + ("" if not n_uncertified else
                     ", NOT certified" if n_uncertified == len(out) else
                     f", NOT certified at {n_uncertified} of {len(out)} x values")
                  + "), analysis.stability")
    if y_name in ("servo_delay", "sensor_latency", "human_delay"):
        method += "; pieces are closed runs [first, last] of stable whole-step values"
    return tuple(out), method, tuple(closed)


def boundary_of(cells, **fixed):
    """The exact boundary of a map computed without it.

    ``cells`` is :func:`analysis.gainmap.gain_map` ``(task, user, x=...,
    y=..., boundary=False, **fixed)``; ``fixed`` the same fixed keywords
    (not ``x``, ``y``, ``method``, ``y_spacing``).  The boundary is the one
    ``gain_map`` computes with ``boundary=True``, from the same axis values,
    resolved keywords and cells (:func:`_boundary`), so that a program can
    have a map's cells before its boundary (``scripts/gain_map.py``: the
    figures' shared colour range).  A box map (a range among ``fixed``,
    :mod:`analysis.boxmap`) has its own boundary: refused.

    Returns
    -------
    (boundary, boundary_method, boundary_closed)
        The three :class:`analysis.gainmap.GainMap` fields.
    """
    if any(isinstance(v, (tuple, list)) for v in fixed.values()):
        raise ValueError("boundary_of: a box map (a range among the fixed keywords) "
                         "computes its boundary in analysis.boxmap.box_gain_map")
    params = _resolve(cells.task, cells.user, fixed)
    return _boundary(cells.task, cells.user, cells.x_name, cells.y_name,
                     np.asarray(cells.x), np.asarray(cells.y), params,
                     np.asarray(cells.spectral_radius))


def _pieces_over(res, top):
    """Pieces of a :class:`analysis.stability.StableSet` with their closed ends;
    a periodic set is repeated up to ``top`` (at least one period)."""
    pieces = [(float(a), float(b)) for a, b in res.intervals]
    ends = [tuple(c) for c in res.to_dict()["closed"]]
    if res.period is not None and pieces:
        lo0, hi0 = res.searched
        k = 1
        while lo0 + k * res.period < top:
            for (a, b), c in zip(res.intervals, res.to_dict()["closed"]):
                a2, b2 = a + k * res.period, b + k * res.period
                if pieces[-1][1] == a2 and a2 != lo0 + k * res.period:
                    pieces[-1] = (pieces[-1][0], b2)
                else:
                    pieces.append((a2, b2))
                    ends.append((False, False))
            k += 1
    return tuple(pieces), tuple(ends)
