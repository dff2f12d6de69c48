r"""The one-parameter family of the table route (:mod:`analysis.polytable`).

Per group of cells: the per-column minima and maxima of the coefficients
(:func:`_column_stats`, :func:`_pivot_stats`), the fit ``c(b) = c0 + b r``
of one parameter ``b`` (:func:`_one_parameter_family`), the route choice
(:func:`_fits_family`: at most a fraction of the cells off the fit) and a
chunk's coefficient columns (:func:`_columns`).  The fit is a route choice,
not a certificate: the cells are checked one by one against it
(:func:`analysis.polychunk._interval_ok`, :func:`analysis.polypair._pair_cells`).
"""

from __future__ import annotations

import math

import numpy as np

from . import polyprofile as _prof
from .polystab import _U

__all__ = []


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
