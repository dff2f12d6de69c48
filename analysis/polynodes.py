r"""The nodes route of the certified spectral radius (any group of polynomials).

For groups that are not a one-parameter family (a grid whose coefficients
vary in two parameters, a Monte Carlo batch): nodes on a coarse sub-grid
with their dominant root and a separating circle (:func:`_node_certificates`),
every cell by Newton on its dominant root from its nearest node and Rouche's
theorem against the node's polynomial on that circle (:func:`_radius_nodes`).
On grids of long delay lines every cell first tries Rouche against its own
top part (:func:`analysis.polydelay._delay_line_radius`); for ``z^e T + b``
the cells left go to the ring stage (:func:`_ring_stage`: first the ring's
shape, :mod:`analysis.polyshape`, from one or two polished branches and no
count; then the ring's two largest branches and ``T``'s outer root, one
circle count) and what it
leaves to the cluster stage (:func:`_cluster_stage`: warm starts from the
grid neighbours, the delay ring's branches and the node's roots, certified
by inclusion discs and one circle count, :mod:`analysis.polycluster`); at
most :data:`_TAIL_EIGVALS` cells left then take eigenvalues, more the
nodes.  The dispatcher is :func:`analysis.polyradius._radius_of_coefficients`.

The certificate kernels and the shared helpers are called as
:mod:`analysis.polyradius` names them (``_pr._circle_count``,
``_pr._certified_radius``, ``_pr._delay_line_radius``, ...), so that one
replacement there reaches every route.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from . import polyprofile as _prof
from .polydelay import top_split
from .polyring import ring_pair_starts, ring_starts
from .polystab import (
    _NEWTON_MAX_ITER,
    _RHO_TOL,
    _U,
    _dominant_of_roots,
    _min_separation,
    _take,
    _take_cols,
)
from .polyaberth import _scaled_roots
from .polychunk import _newton_dominant
from .polytable import _DOM_CHUNK, _WINDING_K, _first_steps
# analysis.polyradius's names, looked up at call time (one facade, polytable's)
from .polytable import _pr

__all__ = []

#: Passes of the cluster stage (:func:`_cluster_stage`): each spreads the
#: decisions one cell further along the rows and columns.
_CLUSTER_PASSES = 64

#: Delay-ring branches per cell as warm starts of the cluster stage
#: (:func:`analysis.polyring.ring_starts`: the nearest branch to the ring's
#: widest direction and one either side; the dominant root and the next
#: modulus below it).  Warm starts only: nothing is concluded from them.
#: On the README rcm/human map 3 against 5 polishes 29k fewer starts; 4 of
#: its 40 000 spectral radii move, by <= 1.1e-16 (another converged start
#: of the same root), no decision changes.
_RING_STARTS = 3

#: Relative offset from the real axis of ``T``'s real outer root as a warm
#: start of :func:`_ring_stage`.  On the README rcm/human map's 9 597 cells
#: (3 301 such starts): 1e-3 polishes 123.8k start-steps and decides 9 529
#: cells, 1e-2 107.2k and 9 564 but leaves 3 radii 1.3e-12..7.8e-12 from
#: their 60-digit values (slower Newton at near-double pairs; 1e-3: exact
#: to 1e-16 there), 1e-4 126.7k and 9 475.  Since the shape certificate
#: (analysis.polyshape) this stage sees 934 cells; with :data:`_RING_OFF`,
#: 1e-3 leaves 230 of these starts over 10 Newton steps (up to 20), 5e-3 6
#: (at most 13), the same 934 cells certified, but 5e-3 left radii of 100
#: random rcm/human maps (24 x 24, seed 31) up to 5.1e-12 from their
#: 40-digit roots (human delay 29 ticks: three cells at 2.3e-12..5.1e-12,
#: 1e-3: 1.1e-16), so 1e-3 stays.
_T_OFF = 1e-3

#: Relative offset from the real axis of a real first ring start
#: (:func:`analysis.polyring.ring_pair_starts`' branch on the real axis, where
#: the widest direction is ``theta^* = 0``) in :func:`_ring_stage`: Newton
#: from a real start stays real, so it cannot reach the near-real complex
#: pair that such a branch often is at the switch between ``T``'s real root
#: and the ring.  On the README rcm/human map's 934 cells left by the shape
#: certificate (405 real first starts): without it 230 of them never
#: converged (relative steps ~1e-2 for all 20 steps); 5e-3 converges all
#: 934 within 10 steps (3e-3: 11, 1e-2: 11, 2e-2: 11) and the stage
#: certifies 934 cells against 931.  Warm starts only: the certificate is
#: the disc and the count, as for every start.
_RING_OFF = 5e-3

#: At most this many cells left by the ring and cluster stages of a grid
#: take eigenvalues (the caller's fallback, counted) instead of the nodes
#: route: on the README rcm/human map the two it leaves are near-double
#: dominant pairs (Im 1.8e-4 and 3.3e-4 of a 0.9375 modulus) whose
#: polished discs (6e-10, 1.2e-9) are wider than the tolerance, and the
#: nodes route spent 9 ms on them to the same fallback.
_TAIL_EIGVALS = 4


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
            count, okc = _pr._circle_count(a, dev, K)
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
                c8, ok8 = _pr._circle_count(a[again], dev[again], K8)
                d8 = ((2.0 * np.pi / K8) * ((A[again] + dev[again]) @ np.minimum(j, nd - j))
                      + dev[again].sum(axis=1)
                      + 10.0 * math.log2(K8) * math.sqrt(K8) * _U * A[again].sum(axis=1))
                v8 = np.abs(np.fft.fft(a[again], n=K8, axis=1)).min(axis=1)
            L[again] = v8 - d8
            good[again] = ok8 & (c8 == nd - k[todo][again]) & (L[again] > 0)
        sel = todo[good]
        Rs[sel], Ls[sel], ok[sel] = R[good], L[good], True
    return Rs, Ls, ok


#: Rows per call of the first pass (analysis.polydelay._delay_line_radius)
#: where the process keeps glibc's freed heap (analysis.heap, made by the
#: programs): the map's whole chunk, 5x fewer numpy calls than 8 192-row
#: pieces on the README rcm/human map's 40 000 cells.  Without the setting
#: its larger temporaries are faulted in again each map (5 638 against 1 982
#: faults a map) and 8 192 rows are faster.  In-process A/B, min of 25
#: interleaved, load 8.7: kept 40.35 / 40.62 -> 38.23 / 38.99 ms, glibc's
#: defaults 51.92 / 50.66 -> 80.41 / 62.75 ms.  The rows are independent:
#: the same results at any chunk.
_FIRST_PASS_WHOLE = 65536
#: A fixed first-pass chunk (tests, measurements); None: by the heap setting.
_FIRST_PASS_CHUNK = None
_HEAP_MODULE = __name__.rpartition(".")[0] + ".heap"


def _first_pass_chunk():
    """Rows per first-pass call: :data:`_FIRST_PASS_WHOLE` where
    :func:`analysis.heap.keep_freed_heap` made its setting in this process
    (looked up in ``sys.modules``: the library never imports the module),
    else ``_DOM_CHUNK``."""
    if _FIRST_PASS_CHUNK is not None:
        return _FIRST_PASS_CHUNK
    heap = sys.modules.get(_HEAP_MODULE)
    return _FIRST_PASS_WHOLE if heap is not None and heap.kept() else _DOM_CHUNK


def _radius_nodes(compute, shape, chunks, nd, cols, exps, chunk_cells, progress,
                  crel, const, defer=False):
    r"""Certified dominant root of any group: Newton from nodes, Rouche to them.

    Nodes: the coarse sub-grid of ``shape`` (every ``analysis.polyradius._COARSE_STRIDE``-th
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
    cell.  On grids of long delay lines the first pass, the ring stage and
    the cluster stage come first (module docstring); when they leave at
    most :data:`_TAIL_EIGVALS` cells, those fall back at once (no nodes).
    Returns ``(rho, n_fallback)``.
    """
    size = int(np.prod(shape))
    rho = np.empty(size)
    grid = len(shape) >= 2  # a grid (a Monte Carlo batch has no neighbours)
    zdom = np.full(size if grid else 0, np.nan + 0j)  # certified dominant roots
    # the first pass's roots go into zdom only before the cluster stage or
    # the nodes read or write it (the README rcm/human map needs neither:
    # its ring stage decides every cell the first pass leaves, and zdom is
    # read by the cluster stage's grid neighbours alone)
    first_z = []  # (p0, its roots' function, ok) of each first-pass slice

    def zdom_now():
        for p0_, z_, ok_ in first_z:
            zdom[p0_ + np.flatnonzero(ok_)] = z_()[ok_]
        first_z.clear()
        return zdom
    # grids of long delay lines: every cell first by Rouche against its own
    # top part (analysis.polydelay); the nodes below serve the cells left
    left_pos, left_cv = None, None
    if grid and top_split(exps, nd) is not None:
        lp, lc = [], []
        for osl, co_all in chunks:
            cv_all = co_all[:, cols]
            for isl in _pr._slices(osl.stop - osl.start, _first_pass_chunk()):
                cv = cv_all[isl]
                if cv.ndim != 2 or cv.strides[0] != cv.itemsize:
                    # (columns kept contiguous as the closed forms give them,
                    # :func:`analysis.polystab._take_cols`: no copy; the
                    # kernels' arithmetic is elementwise, the same values)
                    cv = np.ascontiguousarray(cv)
                with _prof.stage("first pass", cv.shape[0]):
                    r, z, ok = _pr._delay_line_radius(cv, exps, nd, crel, details=False)
                p0 = osl.start + isl.start
                rho[p0: p0 + cv.shape[0]] = r
                first_z.append((p0, z, ok))
                bad = np.flatnonzero(~ok)
                lp.append(p0 + bad)
                lc.append(np.ascontiguousarray(_take_cols(cv, bad)))
            if progress is not None:
                progress(osl.stop - osl.start)
        left_pos = np.concatenate(lp)
        left_cv = np.concatenate(lc) if lc else np.zeros((0, cols.size))
        progress = None  # every cell reported
        if left_pos.size and len(exps) == top_split(exps, nd)[0] + 2 and exps[-1] == 0:
            # z^e T + b: the cluster stage with the delay ring's branches as
            # warm starts (no nodes); the nodes below for what it leaves
            rho[left_pos] = np.nan
            left_pos, left_cv = _ring_stage(left_pos, left_cv, nd, exps, crel, rho, zdom)
            if left_pos.size:
                with _prof.stage("ring starts", left_pos.size):
                    rs = ring_starts(left_cv, exps, nd, n=_RING_STARTS)
                left = _cluster_stage(compute, shape, left_pos,
                                      np.full(left_pos.size, np.nan + 0j), rs, nd, cols,
                                      exps, crel, rho, zdom_now(), cv=left_cv)
                keep = np.isin(left_pos, left)
                left_pos, left_cv = left_pos[keep], _take(left_cv, keep)
            if 0 < left_pos.size <= _TAIL_EIGVALS:  # a few cells: eigenvalues
                rho[left_pos] = _pr._undecided(left_cv, cols, nd, defer)
                return rho, [left_pos]
        if not left_pos.size:
            return rho, []
    zdom_now()
    nodes_stage = _prof.stage("nodes", size if left_pos is None else left_pos.size)
    nodes_stage.__enter__()  # (no return before its __exit__ below)
    # small batches (a Monte Carlo delay group): denser nodes, since an
    # undecided cell costs more than a node
    stride = max(2, min(_pr._COARSE_STRIDE, int(math.sqrt(max(size, 1)) / 6)))
    cflat, cshape, nearest, nearest_of = _coarse_nodes(shape, stride)
    nn = cflat.size
    # the nodes needed: all, or the nearest of the cells the first pass left
    used = np.arange(nn) if left_pos is None else np.unique(nearest_of(left_pos))
    cvn = np.full((nn, cols.size), np.nan)
    zn = np.full(nn, np.nan + 0j)
    kn = np.zeros(nn, dtype=np.int64)
    r1 = np.full(nn, np.nan)
    r2 = np.full(nn, np.nan)
    cchunk = max(1, min(chunk_cells, _pr._CHUNK_BYTES // (8 * 3 * nd * nd)))
    croots = np.full((nn, nd), np.nan + 0j)
    for sl in _pr._slices(used.size, cchunk):
        cvn[used[sl]] = compute(cflat[used[sl]])[:, cols]
    if grid:
        sub = [a[used] for a in (zn, kn, r1, r2)]
        need = used[_nodes_by_cluster(cvn[used], exps, nd, crel, *sub)]
        zn[used], kn[used], r1[used], r2[used] = sub
    else:
        need = used
    croots[:, 0] = zn  # the nodes decided above: their dominant root (a warm start)
    for sl in _pr._slices(need.size, cchunk):  # the other nodes: companion roots
        ix = need[sl]
        croots[ix] = _scaled_roots(cvn[ix], cols, nd)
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
            for sub in _pr._slices(left_pos.size, _DOM_CHUNK):
                yield left_pos[sub], left_cv[sub], None
            return
        for osl, co_all in chunks:
            cv_all = co_all[:, cols]
            for isl in _pr._slices(osl.stop - osl.start, _DOM_CHUNK):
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
            rb, okb = _pr._certified_radius(_take(cv, bad), exps, nd, croots[ci[bad]],
                                        csep[ci[bad]], crel=crel)
            r[bad] = rb
            bad = bad[~okb]
        if bad.size and grid:
            pend.append((pos_b[bad], z[bad]))
            r[bad] = np.nan
        elif bad.size:
            rho[pos_b] = r
            left_b, cvb = _own_roots_stage(pos_b[bad], np.ascontiguousarray(_take(cv, bad)), cols,
                                           exps, nd, crel, rho)
            r = rho[pos_b]
            if left_b.size:
                fb.append(left_b)
                rho[left_b] = _pr._undecided(cvb, cols, nd, defer)
                r = rho[pos_b]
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
            with _prof.stage("nodes", ci.size):
                croots[ci] = _scaled_roots(cvn[ci], cols, nd)
            left = _cluster_stage(compute, shape, left, np.full(left.size, np.nan + 0j),
                                  croots[nearest_of(left)], nd, cols, exps, crel, rho,
                                  zdom)
        if left.size:
            cvl = np.ascontiguousarray(compute(left)[:, cols])
            left, cvl = _own_roots_stage(left, cvl, cols, exps, nd, crel, rho)
        if left.size:
            with _prof.stage("nodes", left.size):  # companion roots, unless deferred
                rho[left] = _pr._undecided(cvl, cols, nd, defer)
            fb.append(left)
    return rho, fb


def _own_roots_stage(pos, cv, cols, exps, nd, crel, rho, tol=_RHO_TOL):
    """The last certificate of the cells ``pos`` (coefficients ``cv``) that
    every other stage left: the cluster certificate
    (:func:`analysis.polycluster._cluster_radius`: Newton from the cell's own
    outermost companion roots, :func:`analysis.polyaberth._scaled_roots`,
    their inclusion discs and one count of the roots inside a circle below
    them) instead of uncertified eigenvalues.  Writes ``rho`` where it
    holds; returns ``(pos, cv)`` of the cells left.  About the cost of the
    eigenvalue fallback it replaces (a companion solve a cell)."""
    from .polycluster import _cluster_radius, node_starts

    with _prof.stage("own roots", pos.size):
        roots = _scaled_roots(cv, cols, nd)
        r, _, ok = _cluster_radius(cv, exps, nd, crel, node_starts(roots), tol=tol)
    rho[pos[ok]] = r[ok]
    keep = np.flatnonzero(~ok)
    return pos[keep], _take(cv, keep)


def _own_roots_cells(cv, cols, exps, nd, crel, z, tol=_RHO_TOL):
    """:func:`_own_roots_stage` for the table route's last cells (their
    coefficients ``cv``, Newton iterates ``z``): ``(rho, ok)``.

    Not tried where no inclusion disc about the iterate can be accepted: the
    disc's rounding part alone, ``nd gamma S(|z|) / |p'(z)|`` (``gamma = 10
    (nd + 1) eps + crel``, :func:`analysis.polystab._disc_bound`), exceeds
    half the tolerance ``tol max(1, |z|)`` (a near-double dominant pair: the
    README path/human map's one such cell, 0.6427 +- 0.0027i, has 1.3e-9
    against 1e-9; the attempt would cost ~3.5 ms there).  Measured on random
    path/human designs (6 x 80 maps): the 124 cells the table route left to
    eigenvalues are all certified, their rounding parts at most 1.8e-10."""
    from .polystab import _sparse_horner

    rho = np.full(cv.shape[0], np.nan)
    ok = np.zeros(cv.shape[0], dtype=bool)
    with np.errstate(all="ignore"):
        g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
        az = np.abs(z)
        _, dp = _sparse_horner(z, [cv[:, j].astype(complex) for j in range(cv.shape[1])], exps)
        S, _ = _sparse_horner(az, [np.abs(cv[:, j]) for j in range(cv.shape[1])], exps)
        hopeless = 2.0 * nd * g * S / np.abs(dp) > tol * np.maximum(1.0, az)
    try_ = np.flatnonzero(~hopeless)
    if try_.size:
        left, _ = _own_roots_stage(try_, np.ascontiguousarray(_take(cv, try_)), cols, exps, nd,
                                   crel, rho, tol)
        ok[try_] = True
        ok[left] = False
    return rho, ok


def _ring_stage(pos, cv, nd, exps, crel, rho, zdom):
    """The cells ``pos`` (coefficients ``cv``) of ``z^e T + b`` that the first
    pass left: first by the ring's shape (:func:`analysis.polyshape.shape_radius`,
    the branches next to the ring's widest direction, no count; 8 323 of
    the README rcm/human map's 9 597), the others by the cluster certificate
    (:func:`analysis.polycluster._cluster_radius`) from three warm starts
    each and one radius: the two largest branches of the delay ring
    (:func:`analysis.polyring.ring_pair_starts`) and ``T``'s outer root (off
    the real axis by :data:`_T_OFF` of its modulus where real, so that
    Newton can reach a complex pair it turns into), where it is above the
    second branch; a real first branch is moved off the axis likewise
    (:data:`_RING_OFF`).  Most such cells have their two
    largest roots there; the count on the circle between them certifies (a
    wrong start only makes it disagree).  Writes ``rho`` and ``zdom``;
    returns ``(pos, cv)`` of the cells left (for :func:`_cluster_stage`)."""
    from .polycluster import _cluster_radius
    from .polyshape import shape_radius

    # first the ring's shape (analysis.polyshape: one or two polished
    # branches, no count); the cells it leaves as before
    r, z, ok = shape_radius(cv, exps, nd, crel)
    if ok.any():
        sel = pos[ok]
        rho[sel], zdom[sel] = r[ok], z[ok]
        left = np.flatnonzero(~ok)
        pos, cv = pos[left], _take(cv, left)
        if not pos.size:
            return pos, cv
    with _prof.stage("ring starts", pos.size):
        st = _ring_stage_starts(cv, exps, nd)
    with _prof.stage("cluster stage", pos.size):
        # (the starts are ring branches and T's root, next to the roots:
        # no lost-start test, analysis.polycluster._polish; steps at most 20:
        # 14 left the README map bitwise unchanged but moved 336 radii of 160
        # random rcm/human maps by up to 5.2e-12, 66 of them away from
        # eigvals, a less converged start's disc taken)
        r, z, ok = _cluster_radius(cv, exps, nd, crel, st, tries=1, lost=False)
        sel = pos[ok]
        rho[sel] = r[ok]
        zdom[sel] = z[ok]
        bad = np.flatnonzero(~ok)
        return pos[bad], _take(cv, bad)


def _ring_stage_starts(cv, exps, nd):
    """The three warm starts (m, 3) of :func:`_ring_stage`'s cluster
    certificate: the two largest ring branches
    (:func:`analysis.polyring.ring_pair_starts`; a real first one off the
    axis by :data:`_RING_OFF` of its modulus) and ``T``'s outer root (off the
    axis by :data:`_T_OFF` where real; nan where it is not above the second
    branch).  Warm starts only."""
    from .polycluster import top_starts

    m = cv.shape[0]
    st = np.empty((m, 3), dtype=complex)
    st[:, :2] = ring_pair_starts(cv, exps, nd)
    ts = top_starts(cv, exps, nd)
    with np.errstate(invalid="ignore"):
        s0 = st[:, 0]  # a real branch off the axis (_RING_OFF)
        st[:, 0] = np.where(s0.imag == 0, s0 + 1j * _RING_OFF * np.abs(s0), s0)
        at = np.where(np.isfinite(ts), np.abs(ts), -1.0)
        t0 = ts[np.arange(m), np.argmax(at, axis=1)] if ts.shape[1] else \
            np.full(m, np.nan + 0j)
        t0 = np.where(t0.imag == 0, t0 + 1j * _T_OFF * np.abs(t0), t0)
        # only where it is above the second branch (else not a candidate)
        st[:, 2] = np.where(np.abs(t0) > np.abs(st[:, 1]), t0, np.nan)
    return st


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


def _cluster_stage(compute, shape, pos, zown, roots, nd, cols, exps, crel, rho, zdom,
                   cv=None):
    """The cluster stage (:mod:`analysis.polycluster`) for the grid cells at
    flat positions ``pos`` that the nodes left undecided.

    Warm starts: the certified dominant roots of the four grid neighbours
    (``zdom``), the cell's own Newton iterate ``zown``, the roots of the
    top part of its polynomial (:func:`analysis.polycluster.top_starts`) and the
    :data:`analysis.polycluster.NODE_STARTS` outermost roots of its nearest
    node (``roots``).  Cells still undecided are retried while a neighbour
    of theirs was newly decided (the decisions spread along the rows and
    columns), at most ``_CLUSTER_PASSES`` times.  ``cv``: the cells'
    nonzero coefficients when the caller has them (else computed).  Writes
    ``rho`` and ``zdom``; returns the positions still undecided.
    """
    with _prof.stage("cluster stage", pos.size):
        return _cluster_stage_body(compute, shape, pos, zown, roots, nd, cols, exps, crel,
                                   rho, zdom, cv)


def _cluster_stage_body(compute, shape, pos, zown, roots, nd, cols, exps, crel, rho, zdom,
                        cv=None):
    from .polycluster import _cluster_radius, grid_neighbours, node_starts, top_starts

    cv = np.ascontiguousarray(compute(pos)[:, cols] if cv is None else cv)
    base = np.concatenate([zown[:, None], top_starts(cv, exps, nd), node_starts(roots)],
                          axis=1)
    remaining = np.ones(pos.size, dtype=bool)
    todo = np.arange(pos.size)
    for it in range(_CLUSTER_PASSES):
        nb = grid_neighbours(zdom, shape, pos[todo])
        starts = np.concatenate([nb, base[todo]], axis=1) if it == 0 else nb
        r, z, ok = _cluster_radius(_take(cv, todo), exps, nd, crel, starts)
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
