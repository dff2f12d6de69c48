r"""The Edge Theorem route of :mod:`analysis.robust` (the tick-rate loop).

Vertex plants, the jointly affine rank-one split of the loop in the gain and
the operator's parameters (checked, never assumed), the closed-form crossing
curves of every box edge, the exact one-parameter test on the edges, and the
re-check of every interior end one tolerance outside.  The method and its
certificate are described in :mod:`analysis.robust`; this module holds the
computation (split out to keep that module to one screenful of topics).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ._common import (
    _circle_crossings,
    _kd_from_g,
    _pieces_with_proofs,
    _runs,
    _spectral_radius,
)

__all__ = []

#: Relative tolerance of the structure checks.
_RTOL = 1e-8

#: Frequency grid of the edge curves (rad/sample): geometric near 0, then uniform.
_W_GRID = np.unique(np.concatenate([np.geomspace(1e-6, 2e-2, 400),
                                    np.linspace(2e-2, np.pi - 1e-6, 3000)]))


# --------------------------------------------------------------------------
# plants at the vertices
# --------------------------------------------------------------------------
def _plants(task, user, design, ops, kds):
    """``A`` of shape (len(ops), len(kds), n, n) and ``dt``."""
    import symbolic

    out, dt = [], math.nan
    for op in ops:
        kw = dict(design)
        kw.update(op)
        pa = symbolic.plant_arrays(task, user, kind="closed", k_d=np.asarray(kds), **kw)
        out.append(pa.A)
        dt = pa.dt
    return np.stack(out), dt


def _rank_one(M):
    U, s, Vt = np.linalg.svd(M)
    root = math.sqrt(s[0])
    # a 1 x 1 matrix (the one-state loop) is rank one exactly: no s[1]
    return U[:, 0] * root, Vt[0] * root, (s[1] / s[0] if s.size > 1 and s[0] > 0 else 0.0)


def _edge_structure(task, user, design, axes, box):
    """Vertex plants and the joint affine rank-one split, or None (not affine).

    Returns ``dict(verts, A0, u, vg, V, dt)``: ``verts`` (V, d) of 0/1 bits,
    ``A0`` (V, n, n) the vertex plants at ``g = 0``, ``u`` the common column,
    ``vg`` the fixture row, ``V`` (d, n) the row of each axis per full range.
    """
    d = len(axes)
    bits = np.array(list(itertools.product((0, 1), repeat=d)), dtype=int).reshape(2 ** d, d)
    ops = [{a: box[a][b] for a, b in zip(axes, row)} for row in bits]
    quarter = [{a: box[a][0] + (0.25 * (box[a][1] - box[a][0]) if j == i else 0.0)
                for j, a in enumerate(axes)} for i in range(d)]
    kds = np.array([0.0, 0.5, 0.2])  # g = 0, 1, 0.25
    A, dt = _plants(task, user, design, ops + quarter, kds)
    Av, Aq = A[:len(ops)], A[len(ops):]
    scale = float(np.abs(A).max()) + 1e-300
    Mg = Av[:, 1] - Av[:, 0]
    ok = np.abs(Mg - Mg[:1]).max() <= _RTOL * scale            # no g x theta terms
    ok &= np.abs(Av[:, 2] - Av[:, 0] - 0.25 * Mg).max() <= _RTOL * scale  # affine in g
    slopes = []
    for i in range(d):
        lo_i = bits[:, i] == 0
        hi_rows = [int(np.nonzero((bits == np.where(np.arange(d) == i, 1, r)).all(1))[0][0])
                   for r in bits[lo_i]]
        D = Av[hi_rows, 0] - Av[lo_i, 0]
        ok &= np.abs(D - D[:1]).max() <= _RTOL * scale          # no theta_i x theta_j terms
        ok &= np.abs(Aq[i, 0] - Av[0, 0] - 0.25 * D[0]).max() <= _RTOL * scale  # affine
        slopes.append(D[0])
    if not ok:
        return None
    u, vg, err = _rank_one(Mg[0])
    stack = np.hstack([Mg[0]] + slopes)
    s = np.linalg.svd(stack, compute_uv=False)
    if err > _RTOL or (s.size > 1 and s[1] > _RTOL * s[0]):
        return None
    uu = float(u @ u)
    V = np.array([D.T @ u / uu for D in slopes]).reshape(d, -1)
    for D, vi in zip(slopes, V):
        if np.abs(D - np.outer(u, vi)).max() > _RTOL * scale:
            return None
    return dict(bits=bits, ops=ops, A0=Av[:, 0], u=u, vg=vg, V=V, dt=dt)


def _edges(bits):
    """Pairs ``(a, b, axis)`` of vertex indices joined by a box edge."""
    out = []
    for a, ra in enumerate(bits):
        for i in range(bits.shape[1]):
            if ra[i] == 0:
                rb = ra.copy()
                rb[i] = 1
                b = int(np.nonzero((bits == rb).all(1))[0][0])
                out.append((a, b, i))
    return out


def _exact_test(st, edges, kds):
    """Exact robust test at gains ``kds``: per ``k_d`` None when every
    polytope member is stable, else ``(edge, lambda)`` of a crossing (edge
    -1: the reference vertex is unstable)."""
    kds = np.asarray(kds, dtype=float)
    g = kds / (1.0 - kds)
    A0, u, vg, V = st["A0"], st["u"], st["vg"], st["V"]
    Ag = A0[0][None] + g[:, None, None] * np.outer(u, vg)[None]
    rho = _spectral_radius(Ag)
    out = [None if r < 1.0 else (-1, 0.0) for r in rho]
    if not edges:
        return out
    K, E, n = kds.size, len(edges), u.size
    Ab = np.empty((K * E, n, n))
    vb = np.empty((K * E, n))
    for j, (a, _, i) in enumerate(edges):
        Ab[j::E] = A0[a][None] + g[:, None, None] * np.outer(u, vg)[None]
        vb[j::E] = V[i]
    ub = np.broadcast_to(u, (K * E, n))
    idx, _, lam, _ = _circle_crossings(Ab, ub, vb)
    hit = np.isfinite(lam) & (lam >= -1e-12) & (lam <= 1.0 + 1e-12)
    for bi, lm in zip(idx[hit], lam[hit]):
        k, j = divmod(int(bi), E)
        if out[k] is None:
            out[k] = (j, float(min(max(lm, 0.0), 1.0)))
    return out


def _curve_sets(st, edges, w=_W_GRID):
    """Non-robust ``g`` intervals of the edge curves (closed form on a grid).

    Returns a list of ``(g_lo, g_hi, edge, lambda_lo, lambda_hi)``: the gains
    at which the edge has a unit-circle root for some ``lambda`` in [0, 1],
    with the ``lambda`` of the two ends (the worst operators).
    """
    bits = st["bits"]
    Qg, Qi = _q_values(st, w)
    out = []
    for j, (a, _, i) in enumerate(edges):
        c = Qi @ bits[a]  # offset of the start vertex from the reference
        r = 1.0 - c
        q = Qi[:, i]
        det = Qg.real * q.imag - Qg.imag * q.real
        with np.errstate(divide="ignore", invalid="ignore"):
            g = (r.real * q.imag - r.imag * q.real) / det
            lam = (Qg.real * r.imag - Qg.imag * r.real) / det
        inside = np.isfinite(g) & (lam >= 0.0) & (lam <= 1.0) & (g >= 0.0)
        # runs of consecutive grid points inside, with a continuous det
        for k, m in _runs(inside, lambda m: det[m + 1] * det[m] > 0):
            seg = slice(k, m + 1)
            gk, lk = g[seg], lam[seg]
            lo_i, hi_i = int(np.argmin(gk)), int(np.argmax(gk))
            glo, ghi = float(gk[lo_i]), float(gk[hi_i])
            glo, llo = _refine(st, j, edges, w, k + lo_i, glo, float(lk[lo_i]), -1)
            ghi, lhi = _refine(st, j, edges, w, k + hi_i, ghi, float(lk[hi_i]), +1)
            out.append((glo, ghi, j, llo, lhi))
    return out


def _modal(st):
    """Modal form of ``(zI - A_r)^{-1} u`` (cached in ``st``), or None when
    it reproduces the direct solve to worse than 1e-8 relative (a defective
    or ill-conditioned ``A_r``): the curves are the candidates only, the
    exact test decides, so a failure here costs time, never soundness."""
    if "modal" not in st:
        A, u = st["A0"][0], st["u"]
        try:
            lam, W = np.linalg.eig(A)
            cu = np.linalg.solve(W, u.astype(complex))
            rows = np.vstack([st["vg"], st["V"]]) @ W  # (1 + d, n)
            z = np.exp(1j * np.array([0.3, 1.1, 2.9]))
            mod = (rows[None] * (cu / (z[:, None] - lam))[:, None, :]).sum(-1)
            x = np.linalg.solve(z[:, None, None] * np.eye(u.size) - A,
                                np.broadcast_to(u.astype(complex), (3, u.size))[..., None])
            ref = x[..., 0] @ np.vstack([st["vg"], st["V"]]).T
            ok = np.abs(mod - ref).max() <= 1e-8 * (np.abs(ref).max() + 1e-300)
            st["modal"] = (lam, cu, rows) if ok else None
        except np.linalg.LinAlgError:
            st["modal"] = None
    return st["modal"]


def _q_values(st, w):
    """``Q_g(e^{jw})`` (W,) and ``Q_i(e^{jw})`` (W, d) on the reference vertex."""
    w = np.atleast_1d(np.asarray(w, dtype=float))
    z = np.exp(1j * w)
    m = _modal(st)
    if m is not None:
        lam, cu, rows = m
        with np.errstate(divide="ignore", invalid="ignore"):
            q = (cu[None] / (z[:, None] - lam[None])) @ rows.T  # (W, 1 + d)
    else:
        A0, u = st["A0"][0], st["u"]
        x = np.linalg.solve(z[:, None, None] * np.eye(u.size) - A0,
                            np.broadcast_to(u.astype(complex), (w.size, u.size))[..., None])
        q = x[..., 0] @ np.vstack([st["vg"], st["V"]]).T
    return q[:, 0], q[:, 1:]


def _curve_point(st, edge, wv):
    a, _, i = edge
    Qg, Qi = _q_values(st, wv)
    Qg, Qi = Qg[0], Qi[0]
    r = 1.0 - Qi @ st["bits"][a]
    q = Qi[i]
    det = Qg.real * q.imag - Qg.imag * q.real
    with np.errstate(divide="ignore", invalid="ignore"):
        g = (r.real * q.imag - r.imag * q.real) / det
        lam = (Qg.real * r.imag - Qg.imag * r.real) / det
    return float(g), float(lam)


def _refine(st, j, edges, w, k, g, lam, sign):
    """Golden-section refinement of an interior extremum of ``g(w)`` on an
    edge curve (``sign`` -1 for a minimum); a grid end or a point with
    ``lambda`` at 0 or 1 is kept as it is."""
    if k == 0 or k == w.size - 1:
        return g, lam
    a, b = w[k - 1], w[k + 1]
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    best = (g, lam)

    def f(x):
        gx, lx = _curve_point(st, edges[j], x)
        if not (0.0 <= lx <= 1.0 and math.isfinite(gx)):
            return math.inf, gx, lx
        return -sign * gx, gx, lx

    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(40):
        if fc[0] < fd[0]:
            b, d, fd = d, c, fc
            c = b - phi * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + phi * (b - a)
            fd = f(d)
    for cand in (fc, fd):
        if math.isfinite(cand[0]) and -sign * cand[1] > -sign * best[0]:
            best = (cand[1], cand[2])
    return best


def _op_on_edge(st, edges, box, axes, j, lam):
    a, b, i = edges[j]
    op = dict(st["ops"][a])
    lo, hi = box[axes[i]]
    op[axes[i]] = lo + lam * (hi - lo)
    return op


def _proved_at(A):
    """``(rho, proved)`` of a stack of matrices: the eigenvalue radius and
    whether its side of 1 is proved by the power/Stein certificate
    (:func:`analysis.matrix_verdict.matrix_verdicts`, for the matrices
    within ``MATRIX_ETA`` of themselves) on the same side."""
    from .matrix_verdict import matrix_verdicts

    rho = _spectral_radius(A)
    stable, proved = matrix_verdicts(A)
    return rho, np.asarray(proved, dtype=bool) & (np.asarray(stable) == (rho < 1.0))


def _edge_method(task, user, design, axes, box, st, tol):
    """Robust pieces of ``[0, 1)`` by the Edge Theorem (one delay value).

    Every vertex piece's test point and the reference vertex at every
    certified piece's two ends are decided by a matrix certificate
    (:func:`_proved_at`), not by ``rho < 1`` as computed (audit11); the
    ``(k_d, rho)`` of the points it does not prove are in
    ``st["unproved"]``, and the result is then not certified."""
    edges = _edges(st["bits"])
    A0, u, vg = st["A0"], st["u"], st["vg"]
    nv = A0.shape[0]
    # exact vertex crossings (D-decomposition in g at every vertex)
    idx, w, gam, _ = _circle_crossings(A0, np.broadcast_to(u, (nv, u.size)),
                                       np.broadcast_to(vg, (nv, u.size)))
    vert = [(float(_kd_from_g(gm)), int(i)) for i, gm in zip(idx, gam)
            if np.isfinite(gm) and gm > 0]
    vert = [(k, i) for k, i in vert if 0.0 < k < 1.0]
    # reference vertex: its stable pieces
    gu = np.outer(u, vg)

    def rho_ref(kds):
        g = np.asarray(kds) / (1.0 - np.asarray(kds))
        return _spectral_radius(A0[0][None] + g[:, None, None] * gu[None])

    # every vertex's exact stable set; the robust set lies in their intersection
    pieces = None
    unproved = st.setdefault("unproved", [])
    for iv in range(nv):
        Av = A0[iv]

        def mats(kds, Av=Av):
            g = np.asarray(kds, dtype=float) / (1.0 - np.asarray(kds, dtype=float))
            return Av[None] + g[:, None, None] * gu[None]

        def rho_v(kds, mats=mats):
            return _spectral_radius(mats(kds))

        def verdict_v(kds, mats=mats):
            return _proved_at(mats(kds))

        got, bad = _pieces_with_proofs([k for k, i in vert if i == iv], 0.0, 1.0, rho_v,
                                       verdict_v)
        unproved += bad
        pv = [dict(lo=lo, hi=hi, lo_closed=lo == 0.0,
                   worst_lo=dict(st["ops"][iv]) if lo > 0 else None,
                   worst_hi=dict(st["ops"][iv]) if hi < 1 else None)
              for lo, hi in got]
        pieces = pv if pieces is None else _intersect(pieces, pv)
    # bad sets (k_d): vertex crossings, real-crossing segments, edge curves
    bad = [(k, k, ("vertex", i, 0.0), ("vertex", i, 0.0)) for k, i in vert]
    real = {}
    for i, wv, gm in zip(idx, w, gam):
        if wv in (0.0, np.pi):
            real[(int(i), float(wv))] = float(gm)
    for j, (a, b, _) in enumerate(edges):
        for wv in (0.0, np.pi):
            ga, gb = real.get((a, wv), math.nan), real.get((b, wv), math.nan)
            if not (np.isfinite(ga) and np.isfinite(gb)):
                continue
            lo, hi = min(ga, gb), max(ga, gb)
            if hi <= 0:
                continue
            lo = max(lo, 0.0)
            la, lb = (0.0, 1.0) if ga <= gb else (1.0, 0.0)
            bad.append((float(_kd_from_g(lo)), float(_kd_from_g(hi)),
                        ("edge", j, la), ("edge", j, lb)))
    for glo, ghi, j, llo, lhi in _curve_sets(st, edges):
        bad.append((float(_kd_from_g(glo)), float(_kd_from_g(ghi)),
                    ("edge", j, llo), ("edge", j, lhi)))

    def operator(tag):
        kind, j, lam = tag
        return dict(st["ops"][j]) if kind == "vertex" else _op_on_edge(st, edges, box, axes, j, lam)

    # subtract the bad sets from the reference pieces
    cur = [(p["lo"], p["hi"], p["worst_lo"], p["worst_hi"]) for p in pieces]
    for blo, bhi, tlo, thi in sorted(bad):
        nxt = []
        for lo, hi, wlo, whi in cur:
            if bhi < lo or blo > hi or (bhi == lo and blo < lo) or (blo == hi and bhi > hi):
                nxt.append((lo, hi, wlo, whi))
                continue
            if blo > lo:
                nxt.append((lo, blo, wlo, operator(tlo)))
            if bhi < hi:
                nxt.append((bhi, hi, operator(thi), whi))
        cur = nxt
    cur = [p for p in cur if p[1] - p[0] > 2 * tol]
    # certify: the exact test at both ends moved in by tol
    certified, result = True, []
    for lo, hi, wlo, whi in cur:
        a = lo if lo == 0.0 else lo + tol
        b = hi - tol
        t = _exact_test(st, edges, [a, b])
        if t[0] is not None or t[1] is not None:
            # the frequency-grid curves missed a fold: exact tests on a grid of
            # the piece, bisection at every change (slow, exact)
            result.extend(_bisect_piece(st, edges, box, axes, lo, hi, wlo, whi, tol))
            continue
        gab = np.array([a, b]) / (1.0 - np.array([a, b]))
        rho_ab, ok_ab = _proved_at(A0[0][None] + gab[:, None, None] * gu[None])
        unproved += [(float(x), float(r)) for x, r, ok in zip((a, b), rho_ab, ok_ab)
                     if not ok]
        if wlo is None and lo > 0.0:
            wlo = dict(st["ops"][0])
        if whi is None and hi < 1.0:
            whi = dict(st["ops"][0])
        result.append(dict(lo=lo, hi=hi, lo_closed=(lo == 0.0), worst_lo=wlo, worst_hi=whi))
    for p in result:
        _tighten(st, edges, box, axes, p, pieces, tol)
    return result, certified and not unproved


def _witness(st, edges, box, axes, r):
    """The operator of an exact test's failure ``r = (edge, lambda)`` (edge
    ``-1``: the first vertex)."""
    j, lam = r
    return dict(st["ops"][0]) if j < 0 else _op_on_edge(st, edges, box, axes, j, lam)


def _bisect_exact(st, edges, good, bad, r_bad, tol):
    """Bisect between ``good`` (the exact test passes) and ``bad`` (it fails
    with ``r_bad``) to ``tol``; returns the new ``(good, bad, r_bad)``."""
    while abs(bad - good) > tol:
        mid = 0.5 * (good + bad)
        r = _exact_test(st, edges, [mid])[0]
        if r is None:
            good = mid
        else:
            bad, r_bad = mid, r
    return good, bad, r_bad


def _tighten(st, edges, box, axes, p, vertex_pieces, tol):
    """Re-check the interior ends of a proved piece one ``tol`` outside by
    the exact test.  An end from a fold of an edge curve found on the
    frequency grid could lie inside the robust set; then the exact test
    passes outside it, and the end is moved out by bisection with the exact
    test (proved by the same rectangle argument: both ends pass, and no
    vertex crosses before the end of the vertices' common piece).  Sets
    ``p["tight"]``: False when an end was moved."""
    p["tight"] = True
    vp = next((v for v in vertex_pieces if v["lo"] <= p["lo"] and p["hi"] <= v["hi"]),
              dict(lo=p["lo"], hi=p["hi"], worst_lo=p["worst_lo"], worst_hi=p["worst_hi"]))

    for end, key, sign in (("hi", "worst_hi", 1.0), ("lo", "worst_lo", -1.0)):
        limit = vp[end]
        x = p[end]
        if not 0.0 < x < 1.0 or abs(limit - x) <= tol:
            continue
        if _exact_test(st, edges, [x + sign * tol])[0] is not None:
            continue  # tight: an operator of the box crosses just outside
        p["tight"] = False
        good, bad, r_bad, step = x + sign * tol, None, None, 4 * tol
        while bad is None:  # outwards until the exact test fails
            y = good + sign * step
            if sign * (y - limit) >= 0:
                y = limit - sign * 0.5 * tol
                if sign * (y - good) <= 0:
                    bad = limit
                    break
            r = _exact_test(st, edges, [y])[0]
            if r is None:
                good, step = y, 2 * step
            else:
                bad, r_bad = y, r
        good, bad, r_bad = _bisect_exact(st, edges, good, bad, r_bad, tol)
        p[end] = bad
        p[key] = _witness(st, edges, box, axes, r_bad) if r_bad is not None else vp[key]


def _bisect_piece(st, edges, box, axes, lo, hi, wlo, whi, tol, n=9):
    """Robust sub-pieces of a candidate piece by exact tests alone."""
    pts = np.linspace(lo if lo == 0.0 else lo + tol, hi - tol, n)
    res = _exact_test(st, edges, pts)
    ok = [r is None for r in res]

    def bisect(good, bad, r_bad):
        good, _, r_bad = _bisect_exact(st, edges, good, bad, r_bad, tol)
        return good, _witness(st, edges, box, axes, r_bad)

    out, i = [], 0
    while i < n:
        if not ok[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and ok[j + 1]:
            j += 1
        if i == 0:
            a, wa = lo, wlo
        else:
            a, wa = bisect(pts[i], pts[i - 1], res[i - 1])
        if j == n - 1:
            b, wb = hi, whi
        else:
            b, wb = bisect(pts[j], pts[j + 1], res[j + 1])
        if b > a:
            out.append(dict(lo=a, hi=b, lo_closed=(a == 0.0), worst_lo=wa, worst_hi=wb))
        i = j + 1
    return out


def _intersect(P, R):
    from .robust import _intersect as f

    return f(P, R)
