r"""Stable ``k_d`` sets for every operator in an impedance box.

A fixture designer's question is not "is it stable for this one arm" but "is
it stable for every person who may hold it" (issue 13).  The operator is
given as a box of its parameters: the arm impedance ``arm_mass`` (kg),
``arm_damping`` (N s/m), ``arm_stiffness`` (N/m) and the corrective
``human_gain`` (N/m; N m/rad on the cone), each a number or a range
``(lo, hi)``, and ``human_delay`` (s) as a range of whole servo ticks, which
are enumerated exactly.  :func:`robust_stable_kd` returns the ``k_d`` set
stable for EVERY operator in the box, with the operator that sets each
boundary (:attr:`analysis.stability.StableSet.worst`).

Method where it provably applies: the Edge Theorem
---------------------------------------------------
At the tick rate (``sensor_period == servo_period``, ``N = 1``) the fixture
gain, the arm terms and the human gain all sit in the one velocity row of
the tick model, so the closed-loop matrix is jointly affine and of rank one,

.. math::

    A(g, \theta) = A_r + u\,\bigl(g\, v_g + \textstyle\sum_i \theta_i v_i\bigr)',
    \qquad g = k_d / (1 - k_d),

and ``det(zI - A) = det(zI - A_r) (1 - g Q_g(z) - sum_i theta_i Q_i(z))``,
``Q_x = v_x'(zI - A_r)^{-1} u``.  This structure is *checked* on the plant
for every call (slopes equal at every vertex, no cross terms, a quarter
point on every axis, one common column ``u``; relative 1e-8), never
assumed.  For a fixed ``g`` the box maps to a polytope of monic polynomials
of one degree, which is Schur stable iff its edges are (Bartlett, Hollot
and Huang, "Root locations of an entire polytope of polynomials: it
suffices to check the edges", Math. Control Signals Systems 1, 1988).  Each
box edge ``theta_a + lambda (theta_b - theta_a)`` gives, per frequency,
two real linear equations in ``(g, lambda)`` (real and imaginary part of
``1 - g Q_g - c_a - lambda Q_e = 0``): closed-form crossing curves
``(g(w), lambda(w))``, evaluated on a frequency grid with the extrema of
``g`` refined (golden section), and the real crossings ``z = +-1`` exactly
(affine in ``lambda`` between the vertices' values).  The candidate pieces
are the reference vertex's stable set minus every curve point with
``0 <= lambda <= 1``.

Certificate.  In the ``(g, lambda)`` plane of one edge the set where a root
is on the unit circle is made of lines (``z = +-1``, and frequencies where
the two equations are dependent) and of curves that end on those lines or
at infinity; so if it meets a rectangle ``[g_1, g_2] x [0, 1]`` it meets the
rectangle's boundary.  The sides ``lambda = 0, 1`` are the vertices, whose
crossings are exact (D-decomposition, :func:`analysis._common._circle_crossings`);
the sides ``g = g_1, g_2`` are checked exactly by a one-parameter
D-decomposition in ``lambda`` at that fixed gain.  So every reported piece
is *proved*: its ends (moved in by the tolerance) pass the exact test on
every edge, no vertex crosses inside it, and the reference vertex is
stable there.  A boundary at a vertex crossing is exact (the vertex's
D-decomposition); a boundary at a fold of an edge curve (not at a vertex)
is the curve's extremum (golden section in the frequency on the closed
form) with its operator on the edge, or, where the exact end test rejected
the candidate piece, the result of bisection with the exact test (within
the tolerance; the operator is the exact test's crossing).  The gaps
between pieces come from the frequency grid: a stable window inside an
unstable gap narrower than the grid's detail can be missed (only ever a
loss, never a false "stable").

Where it does not apply: the lifted loop
-----------------------------------------
With the camera (``N > 1`` ticks per frame, the paper's path) the lifted
characteristic polynomial is a product over the frame's ticks
(:func:`symbolic.plants._lifted_coefficients`): polynomial of degree up to
``N`` in the arm parameters, so no edge result holds.  Then the pieces are
proved by branch and bound (:mod:`analysis.robust_bnb`, method ``"branch
and bound"``): zero exclusion on the unit circle over sub-boxes of the
operator, with the characteristic polynomial enclosed exactly in the
operator (Chebyshev interpolation of degree ``N``, checked against the
closed form) and counterexamples (the worst operators, interior ones
included) cutting the candidate pieces; ``certified=False`` only when a
sub-box stays undecided at the work bound (its sub-boxes in the note).
Without a checked closed form (the controller's own dynamics) the result is
the intersection of the exact stable sets of sampled operators: the
NECESSARY side only, ``certified=False``, method ``"sampled operators"``.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._common import (
    _circle_crossings,
    _kd_from_g,
    _pieces_from_breaks,
    _spectral_radius,
)

__all__ = ["BOX_KEYWORDS", "RobustMargins", "is_box", "split_box", "robust_margins",
           "robust_stable_kd"]

#: Keywords that may be ranges ``(lo, hi)``.
BOX_KEYWORDS = ("arm_mass", "arm_damping", "arm_stiffness", "human_gain",
                "human_delay")

#: The continuous axes (``human_delay`` is enumerated).
_AXES = ("arm_mass", "arm_damping", "arm_stiffness", "human_gain")

#: Boundary tolerance in ``k_d`` of the robust set.
_TOL = 1e-8

#: Relative tolerance of the structure checks.
_RTOL = 1e-8

#: Frequency grid of the edge curves (rad/sample): geometric near 0, then uniform.
_W_GRID = np.unique(np.concatenate([np.geomspace(1e-6, 2e-2, 400),
                                    np.linspace(2e-2, np.pi - 1e-6, 3000)]))

#: Most delay values a box may enumerate.
_MAX_DELAYS = 64


def is_box(params):
    """True when some keyword of :data:`BOX_KEYWORDS` is a range (tuple or list)."""
    return any(k in BOX_KEYWORDS and isinstance(v, (tuple, list))
               for k, v in params.items())


def split_box(params):
    """Split keywords into fixed values and ranges ``{name: (lo, hi)}``.

    A range with ``lo == hi`` is a fixed value.  Raises ``ValueError`` for a
    range that is not two finite numbers ``0 <= lo <= hi``, ``TypeError`` for
    a range given to a keyword that takes none.
    """
    fixed, box = {}, {}
    for k, v in params.items():
        if isinstance(v, (tuple, list)):
            if k not in BOX_KEYWORDS:
                raise TypeError(f"{k}={v!r}: only {BOX_KEYWORDS} take a range (lo, hi)")
            try:
                if len(v) != 2:
                    raise ValueError
                lo, hi = float(v[0]), float(v[1])
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{k}={v!r} must be a number or a range (lo, hi) "
                                 f"of two numbers") from exc
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise ValueError(f"{k}={v!r}: a range needs 0 <= lo <= hi < inf")
            if lo == hi:
                fixed[k] = lo
            else:
                box[k] = (lo, hi)
        else:
            fixed[k] = v
    return fixed, box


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
    return U[:, 0] * root, Vt[0] * root, (s[1] / s[0] if s[0] > 0 else 0.0)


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
        k = 0
        while k < w.size:
            if not inside[k]:
                k += 1
                continue
            m = k
            while m + 1 < w.size and inside[m + 1] and det[m + 1] * det[m] > 0:
                m += 1
            seg = slice(k, m + 1)
            gk, lk = g[seg], lam[seg]
            lo_i, hi_i = int(np.argmin(gk)), int(np.argmax(gk))
            glo, ghi = float(gk[lo_i]), float(gk[hi_i])
            glo, llo = _refine(st, j, edges, w, k + lo_i, glo, float(lk[lo_i]), -1)
            ghi, lhi = _refine(st, j, edges, w, k + hi_i, ghi, float(lk[hi_i]), +1)
            out.append((glo, ghi, j, llo, lhi))
            k = m + 1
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


def _edge_method(task, user, design, axes, box, st, tol):
    """Robust pieces of ``[0, 1)`` by the Edge Theorem (one delay value)."""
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
    for iv in range(nv):
        Av = A0[iv]

        def rho_v(kds, Av=Av):
            g = np.asarray(kds) / (1.0 - np.asarray(kds))
            return _spectral_radius(Av[None] + g[:, None, None] * gu[None])

        pv = [dict(lo=lo, hi=hi, lo_closed=lo == 0.0,
                   worst_lo=dict(st["ops"][iv]) if lo > 0 else None,
                   worst_hi=dict(st["ops"][iv]) if hi < 1 else None)
              for lo, hi in _pieces_from_breaks([k for k, i in vert if i == iv], 0.0, 1.0,
                                                rho_v)]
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
        if wlo is None and lo > 0.0:
            wlo = dict(st["ops"][0])
        if whi is None and hi < 1.0:
            whi = dict(st["ops"][0])
        result.append(dict(lo=lo, hi=hi, lo_closed=(lo == 0.0), worst_lo=wlo, worst_hi=whi))
    return result, certified


def _bisect_piece(st, edges, box, axes, lo, hi, wlo, whi, tol, n=9):
    """Robust sub-pieces of a candidate piece by exact tests alone."""
    pts = np.linspace(lo if lo == 0.0 else lo + tol, hi - tol, n)
    res = _exact_test(st, edges, pts)
    ok = [r is None for r in res]

    def witness(r):
        j, lam = r
        return dict(st["ops"][0]) if j < 0 else _op_on_edge(st, edges, box, axes, j, lam)

    def bisect(good, bad, r_bad):
        while abs(bad - good) > tol:
            mid = 0.5 * (good + bad)
            r = _exact_test(st, edges, [mid])[0]
            if r is None:
                good = mid
            else:
                bad, r_bad = mid, r
        return good, witness(r_bad)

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


def _warning_class():
    from .stability import StabilityWarning

    return StabilityWarning


def _sampled_method(task, user, design, axes, box, n_grid=3):
    """Intersection of the exact stable sets of sampled operators (NOT certified)."""
    d = len(axes)
    levels = [np.linspace(box[a][0], box[a][1], n_grid) for a in axes]
    ops = [dict(zip(axes, vals)) for vals in itertools.product(*levels)] or [{}]
    A, dt = _plants(task, user, design, ops, np.array([0.0, 0.5]))
    out = None
    n = A.shape[-1]
    U, V = np.empty((len(ops), n)), np.empty((len(ops), n))
    for k in range(len(ops)):
        U[k], V[k], _ = _rank_one(A[k, 1] - A[k, 0])
    idx, _, gam, _ = _circle_crossings(A[:, 0], U, V)
    for k, op in enumerate(ops):
        kd = [float(_kd_from_g(gm)) for i, gm in zip(idx, gam)
              if i == k and np.isfinite(gm) and gm > 0]
        Ak0, uv = A[k, 0], np.outer(U[k], V[k])

        def rho(kds, Ak0=Ak0, uv=uv):
            g = np.asarray(kds) / (1.0 - np.asarray(kds))
            return _spectral_radius(Ak0[None] + g[:, None, None] * uv[None])

        pcs = [dict(lo=lo, hi=hi, lo_closed=(lo == 0.0 and rho([0.0])[0] < 1.0),
                    worst_lo=dict(op) if lo > 0 else None,
                    worst_hi=dict(op) if hi < 1 else None)
               for lo, hi in _pieces_from_breaks([x for x in kd if 0 < x < 1], 0.0, 1.0, rho)]
        out = pcs if out is None else _intersect(out, pcs)
    return out, len(ops), dt


def _intersect(P, R):
    """Intersection of two piece lists (dicts with ends and worst operators)."""
    out = []
    for p in P:
        for r in R:
            lo, hi = max(p["lo"], r["lo"]), min(p["hi"], r["hi"])
            if hi <= lo:
                continue
            wl = p["worst_lo"] if p["lo"] >= r["lo"] else r["worst_lo"]
            wh = p["worst_hi"] if p["hi"] <= r["hi"] else r["worst_hi"]
            lc = (p["lo_closed"] or p["lo"] < lo) and (r["lo_closed"] or r["lo"] < lo)
            out.append(dict(lo=lo, hi=hi, lo_closed=lc, worst_lo=wl, worst_hi=wh))
    return out


def _delay_values(design, box):
    T = float(design["servo_period"])
    if "human_delay" not in box:
        return [None]
    lo, hi = box["human_delay"]
    ks = list(range(math.ceil(lo / T - 1e-9), math.floor(hi / T + 1e-9) + 1))
    if not ks:
        raise ValueError(f"human_delay={box['human_delay']!r} holds no whole servo tick "
                         f"({T:g} s)")
    if len(ks) > _MAX_DELAYS:
        raise ValueError(f"human_delay={box['human_delay']!r} holds {len(ks)} whole ticks; "
                         f"at most {_MAX_DELAYS} are enumerated")
    return [k * T for k in ks]


def robust_stable_kd(task, user, *, tol=_TOL, **params):
    """The ``k_d`` set stable for every operator in a box.

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.stable_kd_intervals` (``user="human"`` for a box).
    tol : float, optional
        Boundary tolerance in ``k_d`` (default 1e-8).
    **params
        The keywords of :func:`symbolic.closed_loop` except ``k_d``; those of
        :data:`BOX_KEYWORDS` may be ranges ``(lo, hi)`` (``arm_mass`` kg,
        ``arm_damping`` N s/m, ``arm_stiffness`` N/m, ``human_gain`` N/m,
        ``human_delay`` s, whole servo ticks, enumerated).

    Returns
    -------
    StableSet
        ``.intervals`` the pieces stable for every operator; ``.worst`` per
        piece end a dict ``{"k_d", "end", "operator"}``; ``.box`` the ranges;
        ``.method`` ``"edge theorem"`` (certified, ``N = 1``), ``"branch and
        bound"`` (the lifted loop; certified unless a sub-box stays
        undecided) or ``"sampled operators"`` (``certified=False``, the
        lifted loop with the controller's own dynamics).

    Examples
    --------
    >>> s = robust_stable_kd("path", "human", sensor_period=1/300,
    ...                      sensor_latency=1/300, arm_mass=(0.5, 3.0))
    >>> s.method, s.certified
    ('edge theorem', True)
    """
    from .stability import StableSet, _design

    if not (isinstance(tol, float) and 1e-12 <= tol <= 1e-3):
        raise ValueError(f"tol={tol!r} is outside [1e-12, 1e-3] (a float)")
    fixed, box = split_box(params)
    if not box:  # every range degenerate: the point design
        from .stability import stable_kd_intervals

        return stable_kd_intervals(task, user, **fixed)
    if user != "human":
        raise ValueError(f"a range of {tuple(box)} needs user='human' (got {user!r})")
    design = _design(task, user, fixed, func="stable_kd_intervals", exclude=("k_d",))
    axes = tuple(a for a in _AXES if a in box)
    total, certified, methods, dt, notes, bnb_notes = None, True, set(), math.nan, [], []
    for delay in _delay_values(design, box):
        dsg = dict(design)
        if delay is not None:
            dsg["human_delay"] = delay
        st = _edge_structure(task, user, dsg, axes, box)
        if st is not None:
            pcs, ok = _edge_method(task, user, dsg, axes, box, st, tol)
            certified &= ok
            methods.add("edge theorem")
            dt = st["dt"]
        else:
            from . import robust_bnb

            try:  # the lifted loop: certified by branch and bound
                pcs, ok, info, dt = robust_bnb.lifted_method(task, user, dsg, axes, box, tol)
                certified &= ok
                methods.add("branch and bound")
                bnb_notes.append(robust_bnb.describe(ok, info, tol))
            except robust_bnb.NoFamily:
                pcs, nops, dt = _sampled_method(task, user, dsg, axes, box)
                certified = False
                methods.add("sampled operators")
                notes.append(f"{nops} operators")
        if delay is not None:
            for p in pcs:
                for key in ("worst_lo", "worst_hi"):
                    if p[key] is not None:
                        p[key] = dict(p[key], human_delay=delay)
        total = pcs if total is None else _intersect(total, pcs)
    method = " + ".join(sorted(methods))
    if "human_delay" in box:
        method += " + enumeration"
    if methods == {"branch and bound"}:
        note = bnb_notes[0] if len(set(bnb_notes)) == 1 else " | ".join(
            f"delay {i + 1}: {t}" for i, t in enumerate(bnb_notes))
    elif certified and "branch and bound" in methods:
        note = ("certified for every operator in the box: Edge Theorem on the tick-rate "
                "delays, branch and bound on the lifted ones")
    elif certified:
        note = (f"certified for every operator in the box: Edge Theorem (Bartlett, Hollot "
                f"and Huang 1988) on the jointly affine tick-rate loop, every piece proved "
                f"by exact one-parameter D-decompositions on every box edge at its ends "
                f"(moved in by {tol:g}); a stable window inside an unstable gap finer than "
                f"the frequency grid can be missed (a loss only)")
    else:
        note = ("NOT certified: the lifted loop is polynomial, not affine, in the arm "
                "parameters (no edge result); the pieces are the intersection of the exact "
                f"stable sets of sampled operators ({', '.join(notes) or 'a failed edge test'}): "
                "a necessary condition; the worst operator found destabilises every k_d "
                "outside them, nothing inside is proved for the whole box")
    worst = []
    for p in total:
        for end, key in (("lo", "worst_lo"), ("hi", "worst_hi")):
            if p[key] is not None and 0.0 < p[end] < 1.0:
                worst.append({"k_d": p[end], "end": end,
                              "operator": {k: float(v) for k, v in p[key].items()}})
    if not certified and "sampled" not in method:
        warnings.warn(note, _warning_class(), stacklevel=2)
    return StableSet(parameter="k_d", intervals=tuple((p["lo"], p["hi"]) for p in total),
                     method=method, tolerance=tol, bounds=(0.0, 1.0), dt=dt,
                     design={**dict(task=task, user=user), **design, **box},
                     closed=tuple((bool(p["lo_closed"]), False) for p in total),
                     certified=certified, note=note, worst=tuple(worst),
                     box={k: tuple(v) for k, v in box.items()})


# --------------------------------------------------------------------------
# margins over a box
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustMargins:
    """Margins of a design over an operator box (worst over the box).

    Attributes
    ----------
    k_d : float
        The design's gain.
    stable : bool
        ``k_d`` lies in the robust set (:attr:`stable_set`; proved when
        ``stable_set.certified``).
    certified : bool
        ``stable_set.certified``: the set, ``kd_min``/``kd_max`` and the gain
        margins hold for every operator in the box.
    gain_margin, lower_gain_margin : float or None
        Factors on ``g = k_d / (1 - k_d)`` to the ends of the robust piece
        holding ``k_d`` (inf / None where there is none): the worst over the
        box, from the robust set.
    kd_min, kd_max : float or None
        Ends of that piece.
    gain_margin_operator : dict or None
        The operator setting ``kd_max`` (:attr:`StableSet.worst`).
    phase_margin_deg, delay_margin_s, disk_margin : float or None
        The smallest over the sampled operators (vertices and centre of the
        box, every enumerated delay): an UPPER bound of the worst case, not
        proved (``sampled`` says how many operators).
    worst_operator : dict
        Per sampled margin, the operator giving it.
    sampled : int
        Operators sampled for the phase, delay and disk margins.
    stable_set : StableSet
        The robust ``k_d`` set.
    note : str
        What is proved and what is sampled.
    spectral_radius : float
        The largest over the sampled operators at ``k_d``.
    """

    k_d: float
    stable: bool
    certified: bool
    gain_margin: float | None
    lower_gain_margin: float | None
    kd_min: float | None
    kd_max: float | None
    gain_margin_operator: dict | None
    phase_margin_deg: float | None
    delay_margin_s: float | None
    disk_margin: float | None
    worst_operator: dict = field(default_factory=dict)
    sampled: int = 0
    stable_set: object = None
    note: str = ""
    spectral_radius: float = math.nan

    @property
    def verified(self):
        """True when ``k_d`` is in the robust set and the set is certified."""
        return bool(self.stable and self.certified)

    def to_dict(self):
        """JSON-ready dict (infinities as None)."""
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {"k_d": self.k_d, "stable": self.stable, "certified": self.certified,
                "gain_margin": num(self.gain_margin),
                "gain_margin_infinite": self.gain_margin == math.inf,
                "lower_gain_margin": num(self.lower_gain_margin),
                "kd_min": num(self.kd_min), "kd_max": num(self.kd_max),
                "gain_margin_operator": self.gain_margin_operator,
                "phase_margin_deg": num(self.phase_margin_deg),
                "delay_margin_s": num(self.delay_margin_s),
                "disk_margin": num(self.disk_margin),
                "worst_operator": self.worst_operator, "sampled": self.sampled,
                "box": self.stable_set.to_dict()["box"], "note": self.note}


def robust_margins(task, user, **params):
    """Margins of a design for every operator in a box.

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.margins`.
    **params
        Its keywords (``k_d`` included); those of :data:`BOX_KEYWORDS` may
        be ranges ``(lo, hi)``.

    Returns
    -------
    RobustMargins
        Gain margins from the robust set (:func:`robust_stable_kd`, proved
        where it is certified); phase, delay and disk margins the smallest
        over the box's vertices and centre (an upper bound, sampled).
    """
    from .margins import margins
    from .stability import _design

    fixed, box = split_box(params)
    if "k_d" not in fixed:
        from models.params import paper_design

        fixed["k_d"] = paper_design(task, user)["k_d"]
    k_d = float(fixed.pop("k_d"))
    s = robust_stable_kd(task, user, **fixed, **box)
    piece = s.piece(k_d)
    g = k_d / (1.0 - k_d)
    gm = lgm = lo = hi = op_hi = None
    if piece is not None:
        lo, hi = piece
        gm = math.inf if hi >= 1.0 else (hi / (1.0 - hi)) / g if g > 0 else math.inf
        lgm = (lo / (1.0 - lo)) / g if lo > 0 and g > 0 else None
        op_hi = next((w["operator"] for w in s.worst if w["end"] == "hi"
                      and w["k_d"] == hi), None)
    # sampled: vertices and centre of the box (each delay value)
    design = _design(task, user, fixed, func="margins", exclude=("k_d",))
    axes = [a for a in _AXES if a in box]
    corners = [dict(zip(axes, c)) for c in itertools.product(*(box[a] for a in axes))]
    corners.append({a: 0.5 * (box[a][0] + box[a][1]) for a in axes})
    delays = _delay_values(design, box)
    ops = [dict(c, **({} if d is None else {"human_delay": d})) for c in corners
           for d in delays]
    worst, vals = {}, {"phase_margin_deg": None, "delay_margin_s": None, "disk_margin": None}
    rho = -math.inf
    if piece is None:
        from .spectral import loop_spectral_radius

        rho = max(float(loop_spectral_radius(task, user, k_d=k_d, **{**fixed, **op})[0])
                  for op in ops)
    if piece is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            for op in ops:
                m = margins(task, user, python_control=False, k_d=k_d, **{**fixed, **op})
                rho = max(rho, float(m.spectral_radius))
                for key in vals:
                    v = getattr(m, key)
                    v = -math.inf if v is None else v  # unstable operator: no margin
                    if vals[key] is None or v < vals[key]:
                        vals[key], worst[key] = v, {k: float(x) for k, x in op.items()}
        for key in vals:
            if vals[key] == -math.inf:
                vals[key] = None
    note = ("gain margins and kd_min/kd_max from the robust k_d set ("
            + ("certified" if s.certified else "NOT certified") + f", {s.method}); "
            f"phase, delay and disk margins: the smallest over {len(ops)} sampled "
            f"operators (vertices and centre), an upper bound of the worst case, not proved")
    return RobustMargins(k_d=k_d, stable=piece is not None, certified=bool(s.certified),
                         gain_margin=gm, lower_gain_margin=lgm, kd_min=lo, kd_max=hi,
                         gain_margin_operator=op_hi, worst_operator=worst,
                         sampled=len(ops), stable_set=s, note=note, spectral_radius=rho,
                         **vals)
