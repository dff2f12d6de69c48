r"""Certified spectral radius of a batch of polynomials.

The ``"polynomial"`` method of :func:`analysis.spectral.loop_spectral_radius`
on any batch of monic characteristic polynomials
(:func:`_radius_of_coefficients`, the dispatcher), built on the kernels of
:mod:`analysis.polystab`, :mod:`analysis.polydelay` and
:mod:`analysis.polycluster`.  Its routes:

* one-parameter families (``c(b) = c0 + b r``, checked): the
  **dominant-root route**, a warm-start table with interval certificates and
  Newton on the dominant root only (:mod:`analysis.polytable`);
* other groups of core degree ``> _DOM_MAX_DEGREE``: the **nodes route**,
  with the delay-line first pass and the cluster stage on grids of long
  delay lines (:mod:`analysis.polynodes`);
* the rest: the **all-roots route** (certified Newton on every root from
  exact roots on a coarse sub-grid, :func:`_radius_allroots`).

Cells that do not certify fall back to eigenvalues (the caller's
``fallback``, by default companion eigenvalues) and are counted; with
``verdict=True`` the dispatcher also says per cell whether ``rho < 1`` is
proved, deciding the fallback cells and those within the tolerance of 1 by
a certified zero count (:func:`_verdicts`).  Every name of the two route
modules stays importable from here.
"""

from __future__ import annotations

import numpy as np

from . import polyprofile as _prof
from .polydelay import _delay_line_radius, top_split  # noqa: F401 (routes call it here)
from .polystab import (  # noqa: F401 (the kernels as the routes call them)
    _RHO_TOL,
    _certified_radius,
    _circle_count,
    _companion_roots,
    _min_separation,
    _schur_cohn_count,
    _schur_cohn_point,
    _take,
)

__all__ = []

#: Largest stacked-matrix chunk (bytes) before ``chunk_cells`` is capped.
_CHUNK_BYTES = 64 * 2**20

#: Coarse-grid stride of the warm start (every s-th point along each axis).
_COARSE_STRIDE = 8

#: Largest complex root array per chunk (bytes) in the polynomial path.
_ROOT_BYTES = 8 * 2**20

#: Coefficients cached between the two passes below this size (bytes).
_CACHE_BYTES = 64 * 2**20

#: Every so many cells decide whether a group fits the one-parameter family
#: (:func:`analysis.polyfamily._fits_family`, at most 1 % of them off the
#: fit: the table route; its cells are checked one by one there).
_FIT_STRIDE = 8


class _Rows:
    """Coefficient rows ``(m, width)`` stored by their columns that have a
    term (``cols`` ascending, ``vals`` (m, cols.size)); every other column is
    an exact 0.  What ``compute`` of :func:`_radius_of_coefficients` may
    return instead of the dense rows (the closed forms' ``narrow`` output):
    the routes index it as they index the dense array (``rows[:, cols]``,
    ``rows[:, j]``, ``rows[i]``, ``rows[a:b]``) and get the dense array's
    values, bitwise."""

    __slots__ = ("cols", "vals", "shape", "_pos")

    def __init__(self, cols, vals, width, pos=None):
        self.cols = cols
        self.vals = vals
        self.shape = (vals.shape[0], int(width))
        if pos is None:
            pos = np.full(int(width), -1, dtype=np.int64)
            pos[cols] = np.arange(cols.size)
        self._pos = pos

    @property
    def nbytes(self):
        return self.vals.nbytes

    def column(self, j):
        """Column ``j`` (a view of ``vals``, or zeros)."""
        k = self._pos[j]
        return self.vals[:, k] if k >= 0 else np.zeros(self.shape[0])

    def __getitem__(self, key):
        if isinstance(key, slice):  # rows a:b
            return _Rows(self.cols, self.vals[key], self.shape[1], self._pos)
        if isinstance(key, tuple):
            rows, c = key
            if not (isinstance(rows, slice) and rows == slice(None)):
                raise TypeError("_Rows: only [:, columns] of the columns")
            if isinstance(c, (int, np.integer)):
                return self.column(c)
            k = self._pos[np.asarray(c)]
            if k.size == self.cols.size and np.array_equal(k, np.arange(k.size)):
                return self.vals  # every column with a term, in order: no copy
            if np.all(k >= 0):
                return self.vals[:, k]
            out = np.zeros((self.shape[0], k.size))
            out[:, k >= 0] = self.vals[:, k[k >= 0]]
            return out
        row = np.zeros(self.shape[1])  # one dense row
        row[self.cols] = self.vals[int(key)]
        return row


def _take_rows(co, idx):
    """Rows ``idx`` of a chunk's coefficients (dense rows or :class:`_Rows`)."""
    if isinstance(co, _Rows):
        return _Rows(co.cols, _gather(co.vals, idx), co.shape[1], co._pos)
    return np.take(co, idx, axis=0)


def _gather(vals, idx):
    """``np.take(vals, idx, axis=0)`` of a 2-D array, the same values in a
    C-ordered array.  A closed form's narrow rows are columns of the grid
    (strides ``(8, cells * 8)``): ``np.take`` first copies the whole array to
    C order (a path map's 40 000 x 4 rows, 1.28 MB of fresh pages, ~0.6 ms
    for its 200 verdict rows); here each column is gathered on its own."""
    if vals.ndim != 2 or vals.flags.c_contiguous:
        return np.take(vals, idx, axis=0)
    idx = np.asarray(idx, dtype=np.intp)
    out = np.empty((idx.size, vals.shape[1]), dtype=vals.dtype)
    for j in range(vals.shape[1]):
        np.take(vals[:, j], idx, out=out[:, j])
    return out


def _concat_rows(parts):
    """Rows of several chunks in order (None unless all dense or all
    :class:`_Rows` of the same columns)."""
    p0 = parts[0]
    if all(isinstance(p, _Rows) for p in parts):
        if any(not np.array_equal(p.cols, p0.cols) or p.shape[1] != p0.shape[1]
               for p in parts):
            return None
        return _Rows(p0.cols, np.concatenate([p.vals for p in parts]), p0.shape[1], p0._pos)
    if any(isinstance(p, _Rows) for p in parts):
        return None
    return np.concatenate(parts)


def _slices(n, chunk):
    return [slice(i, min(i + chunk, n)) for i in range(0, n, chunk)]



# the two routes (they call the kernels above through this module)
from .polytable import (  # noqa: E402, F401
    _STRIDES,
    _BOX_SLACK,
    _DOM_CHUNK,
    _DOM_MAX_DEGREE,
    _DOM_NEWTON,
    _DOM_NEWTON_HIGH,
    _SEP_FRACTIONS,
    _TABLE_BASE,
    _TABLE_LEVELS,
    _WINDING_K,
    _box_count_ok,
    _certify_intervals,
    _dominant_table,
    _first_steps,
    _winding_box_ok,
    _winding_ok,
)
from .polyaberth import (  # noqa: E402, F401
    _ABERTH_ITER,
    _ABERTH_MIN_DEGREE,
    _ABERTH_TOL,
    _ABERTH_TOP,
    _aberth,
    _family_roots,
)
from .polychunk import (  # noqa: E402, F401
    _cell_certificates,
    _dominant_chunk,
    _dominant_rescue,
    _interval_ok,
    _late_certificates,
    _newton_dominant,
)
from .polyfamily import (  # noqa: E402, F401
    _column_stats,
    _columns,
    _fits_family,
    _one_parameter_family,
    _pivot_stats,
)
from .polynodes import (  # noqa: E402, F401
    _CLUSTER_PASSES,
    _cluster_stage,
    _cluster_stage_body,
    _coarse_nodes,
    _node_certificates,
    _nodes_by_cluster,
    _own_roots_cells,
    _radius_nodes,
)


def _undecided(cv, cols, nd, defer):
    """Radius of cells no certificate decided: companion eigenvalues, or nan
    when ``defer`` (the caller's ``fallback`` overwrites them in
    :func:`_finish`, so the companion solve would be thrown away)."""
    if defer:
        return np.full(cv.shape[0], np.nan)
    return np.max(np.abs(_companion_roots(cv, cols, nd)), axis=1)


def _finish(rho, shape, fb, fallback):
    """``(rho, n_fallback, positions)``: the cells in ``fb`` (lists of flat
    positions, companion eigenvalues so far) recomputed by
    ``fallback(positions)`` when given (the eigenvalues of the model's own
    matrices: companion matrices of badly scaled coefficients, such as the
    long human delay lines' 1e-30, lose digits); ``positions`` the flat
    positions of those cells (int64, ascending within each route pass)."""
    pos = np.concatenate(fb) if fb else np.zeros(0, dtype=np.int64)
    if pos.size and fallback is not None:
        with _prof.stage("fallback eigenvalues", pos.size):
            rho[pos] = fallback(pos)
    return rho.reshape(shape), int(pos.size), pos


#: Cells of one certified-count call in :func:`_verdicts` (fallback cells
#: and cells within the tolerance of 1: a few per map).
_VERDICT_CHUNK = 4096


def _verdicts(rho, fbpos, compute, cols, exps, nd, crel, tol=_RHO_TOL):
    r"""Per-cell stability verdict of a certified-radius batch, and whether
    it is proved.

    ``rho`` the batch's radii (any shape, flattened in C order as the
    positions), ``fbpos`` the flat positions that fell back to eigenvalues
    (their radius is not certified).  A certified cell's radius lies within
    ``tol max(1, rho)`` of the true one (every route accepts a cell only
    then), so its verdict ``rho < 1`` is proved where ``|rho - 1|`` exceeds
    that.  The other cells (the fallbacks, cells within the tolerance of 1,
    a non-finite radius) get a certified count of the zeros in ``|w| < 1``
    (:func:`analysis.polycluster._count_inside` at ``R = 1`` over the box of
    the coefficients' rounding, ``crel`` included: Schur-Cohn up to degree
    16, the delay ring's crossings, Rouche against the top part, the
    argument principle): all ``nd`` core zeros inside proves stability
    (the stripped zeros at ``w = 0`` are inside too), fewer proves a zero
    on or outside the unit circle (``rho >= 1``: not asymptotically
    stable).  Where no count decides, the cell is not proved (e.g. a root
    on the circle).

    Returns a dict of flat arrays: ``stable`` (bool, the verdict: ``rho <
    1`` except where a count decided it), ``proved`` (bool), ``certified``
    (bool: the radius is certified), the int ``n_counted`` (cells whose
    verdict a count proved) and ``unit_rows`` (int64: the positions, among
    the cells not proved, whose computed rows are exactly ``[1, -1, 0, ...,
    0]``, i.e. ``z^(n-1) (z - 1)``; every cell not proved is checked).
    """
    flat = np.asarray(rho, dtype=float).reshape(-1)
    certified = np.ones(flat.size, dtype=bool)
    certified[np.asarray(fbpos, dtype=np.int64)] = False
    stable = flat < 1.0
    with np.errstate(invalid="ignore"):
        # margin = tol max(1, rho) (1 + 1e-12), proved where |rho - 1| > margin
        # and certified: in place (the same operations; a map's 40 000-cell
        # temporaries are fresh pages each, ~80 page faults apiece)
        margin = np.maximum(1.0, flat)
        np.multiply(margin, tol, out=margin)
        np.multiply(margin, 1.0 + 1e-12, out=margin)
        dist = np.subtract(flat, 1.0)
        np.abs(dist, out=dist)
        proved = np.greater(dist, margin)
        proved &= certified
    todo = np.flatnonzero(~proved)
    n_counted = 0
    if nd == 0:  # every root at 0
        return dict(stable=np.ones(flat.size, dtype=bool),
                    proved=np.ones(flat.size, dtype=bool), certified=certified,
                    n_counted=0)
    unit = []  # positions whose rows are computed as exactly z^(n-1) (z - 1)
    if todo.size:
        from .polycluster import _count_inside

        with _prof.stage("verdict counts", todo.size):
            for sl in _slices(todo.size, _VERDICT_CHUNK):
                pos = todo[sl]
                co = compute(pos)
                cv = np.ascontiguousarray(co[:, cols], dtype=float)
                # rows computed as exactly z^(n-1) (z - 1): a root on the circle
                # within every box, which no count decides (spectral's
                # structural proof takes them); not counted, ~50 us each
                on = np.zeros(pos.size, dtype=bool)
                if cols.size >= 2 and cols[1] == 1:
                    on = (cv[:, 1] == -1.0) & np.all(cv[:, 2:] == 0.0, axis=1)
                    unit.append(pos[on & (cv[:, 0] == 1.0)])
                pos = pos[~on]
                if not pos.size:
                    continue
                count, ok = _count_inside(cv[~on], exps, nd, np.ones(pos.size), crel)
                got = pos[ok]
                stable[got] = count[ok] == nd
                proved[got] = True
                n_counted += int(got.size)
    # every cell not proved had its rows checked: the caller's structural
    # proof of the root at z = 1 (analysis.spectral._unit_root_rows) reads them
    unit = np.concatenate(unit) if unit else np.zeros(0, dtype=np.int64)
    return dict(stable=stable, proved=proved, certified=certified, n_counted=n_counted,
                unit_rows=unit)


def _count_verdicts(co, crel):
    """Stability verdicts of dense monic coefficient rows ``co`` (m, n + 1),
    highest power first, by the certified count of the zeros in ``|w| < 1``
    (:func:`analysis.polycluster._count_inside`, the box widened by the
    coefficients' relative error bound ``crel``); for groups whose
    coefficients are too inexact for a certified radius.  A ``crel`` that
    is not finite proves nothing (every row not proved).  Returns
    ``(stable, proved)``, bool arrays (m,)."""
    from .polycluster import _count_inside

    co = np.asarray(co, dtype=float)
    m = co.shape[0]
    stable, proved = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
    nz = np.any(co != 0.0, axis=0)
    if m == 0 or not nz.any():
        return stable, proved
    nd = int(np.flatnonzero(nz).max())
    if nd == 0:  # every root at 0
        return np.ones(m, dtype=bool), np.ones(m, dtype=bool)
    if not np.isfinite(crel):  # an unbounded (or NaN) bound proves no count
        return stable, proved
    cols = np.flatnonzero(nz[: nd + 1])
    exps = nd - cols
    with _prof.stage("verdict counts", m):
        for sl in _slices(m, _VERDICT_CHUNK):
            cv = np.ascontiguousarray(co[sl][:, cols])
            ok_rows = np.all(np.isfinite(cv), axis=1)
            count, ok = _count_inside(cv, exps, nd, np.ones(cv.shape[0]), float(crel))
            ok &= ok_rows
            stable[sl] = ok & (count == nd)
            proved[sl] = ok
    return stable, proved


def _radius_of_coefficients(compute, shape, chunk_cells, progress=None, coef_rel=None,
                            fallback=None, verdict=False):
    """Worker of :func:`_radius_polynomial` on any batch of polynomials.

    ``compute(ix)`` returns the monic coefficients (highest power first,
    shape ``(m, n + 1)``) of the cells ``ix`` (a slice or an integer array
    into the flattened ``shape``); it is called chunk by chunk.
    ``coef_rel()``, if given, returns a bound on the relative error of every
    coefficient computed so far (called after the first pass); it widens
    every certificate's rounding allowance.  ``fallback(positions)``, if
    given, returns the spectral radius of the cells at those flat positions
    that no certificate decided (default: companion eigenvalues).

    Returns ``(rho, n_fallback, route)``; with ``verdict=True`` a fourth
    item, the per-cell verdict of :func:`_verdicts` (arrays of ``shape``,
    plus ``fallback``: the flat positions that fell back).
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
        if verdict:  # every root at 0: rho = 0 exactly, proved
            ones = np.ones(shape, dtype=bool)
            return np.zeros(shape), 0, "zero", dict(
                stable=ones, proved=ones.copy(), certified=ones.copy(), n_counted=0,
                fallback=np.zeros(0, dtype=np.int64))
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

    def rows_at(pos):
        # the verdicts' rows (ascending flat positions): from the cached chunks
        # where they are kept (the same rows the routes took), else computed
        if cache is None:
            return compute(pos)
        k = np.searchsorted(np.array([sl.stop for sl in slices]), pos, side="right")
        if k[0] == k[-1]:
            return _take_rows(cache[int(k[0])], pos - slices[int(k[0])].start)
        parts = [_take_rows(cache[i], pos[k == i] - slices[i].start)
                 for i in np.unique(k).tolist()]
        rows = _concat_rows(parts)
        return compute(pos) if rows is None else rows

    def done(rho, fb, route):
        rho, nfb, pos = _finish(rho, shape, fb, fallback)
        if not verdict:
            return rho, nfb, route
        v = _verdicts(rho, pos, rows_at, cols, exps, nd, crel)
        for k in ("stable", "proved", "certified"):
            v[k] = v[k].reshape(shape)
        v["fallback"] = pos
        return rho, nfb, route, v
    with _prof.stage("column stats"):
        fam = _one_parameter_family(stats, cols, nd, chunk)
        fam["crel"] = crel
        # the fit is checked cell by cell anyway; here it picks the route (on
        # every _FIT_STRIDE-th cell of the cached chunks, or of the first one:
        # a route choice, not a certificate; the README path/human map's
        # 40 000 cells took 0.5 ms)
        fits = fam is not None and all(_fits_family(c[::_FIT_STRIDE][:, cols], fam)
                                       for c in (cache if cache is not None else [first]))
    if not fits:
        if nd > _DOM_MAX_DEGREE:
            const = stats["min"][cols] == stats["max"][cols]
            rho, fb = _radius_nodes(compute, shape, chunks(), nd, cols, exps,
                                    chunk_cells, progress, crel, const,
                                    defer=fallback is not None)
            route = "delay line" if len(shape) >= 2 and top_split(exps, nd) else "nodes"
            return done(rho, fb, route)
        rho, fb = _radius_allroots(compute, shape, chunks(), nd, cols, exps,
                                   chunk_cells, progress, crel,
                                   defer=fallback is not None)
        return done(rho, fb, "all roots")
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
                pending.append((sl.start + sub.start + bad, _take(cv, bad), z[bad], e[bad],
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
                r, ok, zr_, er_ = _dominant_rescue(cs, b, z_all[sub], e_all[sub], j_all[sub],
                                                   fam, tab)
            bad = np.flatnonzero(~ok)
            if bad.size and nd <= _DOM_MAX_DEGREE:
                # every root from its companion eigenvalue, certified by
                # disjoint discs (the all-roots route's certificate): decides
                # the cells whose Newton iterate only wandered (a complex
                # start between two real roots), ~0.1 ms against the pair
                # cluster's ~0.5 ms per call
                with _prof.stage("all roots", bad.size):
                    cvb = _take(cv, bad)
                    zr = _companion_roots(cvb, cols, nd)
                    rb, okb = _certified_radius(cvb, exps, nd, zr, _min_separation(zr),
                                                crel=crel)
                r[bad[okb]] = rb[okb]
                bad = bad[~okb]
            if bad.size:  # near a double root: both roots of the pair, one count
                from .polycluster import _cluster_radius, pair_starts

                with _prof.stage("pair cluster", bad.size):
                    rb, _, okb = _cluster_radius(np.ascontiguousarray(_take(cv, bad)), exps, nd,
                                                 crel, pair_starts(z_all[sub][bad]))
                r[bad[okb]] = rb[okb]
                bad = bad[~okb]
            if bad.size and nd > _DOM_MAX_DEGREE:  # the cells' own counts (late: costly)
                with _prof.stage("rescue", 0):
                    _late_certificates(cs, np.abs(zr_), zr_, er_, j_all[sub], ok, fam,
                                       tab, rows=bad)
                    got = bad[ok[bad]]
                    r[got] = np.abs(zr_[got])
                    bad = bad[~ok[bad]]
            if bad.size:  # the cluster certificate from the cells' own roots
                rb, okb = _own_roots_cells(np.ascontiguousarray(_take(cv, bad)), cols, exps, nd,
                                           crel, zr_[bad])
                r[bad[okb]] = rb[okb]
                bad = bad[~okb]
            if bad.size:
                fb.append(pos[sub][bad])
                r[bad] = _undecided(_take(cv, bad), cols, nd, fallback is not None)
            rho[pos[sub]] = r
    return done(rho, fb, "dominant")


def _allroots_cluster(cvals, exps, nd, crel, croots, bad, r):
    """Second chance for the cells the all-roots discs leave (disjoint discs
    are impossible at a multiple root, e.g. the deadbeat zeros of a lifted
    loop at ``k_d = 0``, and far warm starts do not separate): the cluster
    certificate (:func:`analysis.polycluster._cluster_radius`: Newton from
    the coarse node's outermost roots, the discs of the dominant ones, one
    count of the roots inside a circle below them), then from the cell's own
    companion roots.  Sets ``r`` where certified; returns the cells left."""
    from .polycluster import _cluster_radius, node_starts

    for how in ("node", "own"):
        if not bad.size:
            break
        cv = np.ascontiguousarray(cvals[bad])
        with _prof.stage("all-roots cluster", bad.size):
            roots = croots[bad] if how == "node" else _companion_roots(cv, nd - exps, nd)
            rb, _, okb = _cluster_radius(cv, exps, nd, crel, node_starts(roots))
        r[bad[okb]] = rb[okb]
        bad = bad[~okb]
    return bad


def _radius_allroots(compute, shape, chunks, nd, cols, exps, chunk_cells, progress,
                     crel=0.0, defer=False):
    """Certified Newton on all roots (:func:`_certified_radius`).

    Warm start: exact roots (companion eigenvalues) on a coarse sub-grid,
    every ``_COARSE_STRIDE``-th point along each axis of ``shape``; every
    point starts from its nearest coarse point.  Points that do not certify
    take the cluster certificate (:func:`_allroots_cluster`), then fall back
    to companion eigenvalues.  Returns ``(rho, n_fallback)``.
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
            bad = np.flatnonzero(~ok)
            if bad.size:  # a multiple or clustered inner root: one count instead
                bad = _allroots_cluster(cvals, exps, nd, crel, croots[ci], bad, r)
            if bad.size:
                fb.append(sl.start + bad)
                r[bad] = _undecided(cvals[bad], cols, nd, defer)
            rho[sl] = r
        if progress is not None:
            progress(osl.stop - osl.start)
    return rho, fb
