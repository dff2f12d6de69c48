r"""Certified robust ``k_d`` sets of the lifted loop by branch and bound.

With the camera read every ``N > 1`` servo ticks (the paper's path) the
lifted characteristic polynomial is polynomial, not affine, in the
operator's parameters, so the Edge Theorem of :mod:`analysis.robust` does not
apply.  This module proves zero exclusion instead.

The family
----------
With ``g = k_d / (1 - k_d)`` and the operator ``q`` (any of ``arm_mass``,
``arm_damping``, ``arm_stiffness``, ``human_gain`` over a box),

.. math::

    p(z; g, q) = a(z; q) + g\, b(z; q),

affine in ``g`` (the fixture gain multiplies one column) and, coefficient by
coefficient, a polynomial of degree at most ``N`` in each parameter: the
tick-rate polynomial ``chi(w)`` of :func:`symbolic.plants._lifted_coefficients`
is affine in ``q`` (the human gain and the arm's backward differences
``c_0, c_1, c_2`` enter one term each), and the lifted ``p`` is a sum of
products of ``N`` values of ``chi``.  Both facts are checked at run time:
the family is interpolated exactly on a tensor grid of ``N + 1`` Chebyshev
points per axis (explicit products by the rounded DCT matrix, every rounding
of the interpolation bounded: :meth:`analysis.robust_family._Family._chebyshev`,
audit14), kept on the total-degree simplex (the
``C(N + d, d)`` terms of degree ``<= N``: 1001 of the 14641 of a 4-axis
grid; the others vanish, their computed values join the rounding bound),
and compared with
:func:`symbolic.plants.characteristic_coefficients` at random operators and
gains (relative 1e-9); a misfit means no certificate (the caller falls back).
With the controller's own dynamics there is no such closed form: the family
of :mod:`analysis.robust_ctrl` builds the same coefficients from the tick
model (a subclass of :class:`_Family`; :func:`lifted_method` picks it).

Zero exclusion (the certificate)
--------------------------------
The set of ``(g, q)`` in ``[g_1, g_2] x box`` is connected and ``p`` is monic
of one degree, so if one member is Schur stable and no member has a root on
the unit circle, every member is stable.  The second condition is proved by
branch and bound over operator sub-boxes ``Q`` and, inside each, rows
``Omega x [g_a, g_b]`` of frequency and gain.  On ``Q``, with the scaled
operator ``u in [-1, 1]^d``, the polynomial is a Chebyshev series
``sum_alpha T_alpha(u) c_alpha(w)``, ``c_alpha(w) = sum_k (a_{alpha,k} + g
b_{alpha,k}) e^{jkw}`` (the cell's coefficients by an exact change of
variables from the box's), and ``e^{jkw} = e^{jkw_c}(1 + jk(w - w_c) + E_k)``,
``|E_k| <= k^2 (w - w_c)^2 / 2``.  So at one gain, on a row,

.. math::

    p \in Z + D(0, R), \qquad
    Z = c_0(w_c) + r_w c_0'(w_c)\,[-1, 1] + \textstyle\sum_i c_{e_i}(w_c)\,[-1, 1],

a zonotope in the complex plane plus a disc: ``R`` holds the nonlinear
terms (the 16 largest evaluated at ``w_c``, the rest by their absolute
sums), the frequency remainders, the tail of tiny coefficients (the delay
line's, below 1e-13 over the whole box) and the rounding bounds.  ``p`` is
affine in ``g``, so on the row it lies in the convex hull of the sets at
``g_a`` and ``g_b``; one direction ``v`` with ``Re(v* x) > 0`` on both (tried:
the centres, the normals of the generators, the nearest vertices) excludes
zero from the row.  The linear part keeps the cancellation that a fold of
the crossing surface needs (the generators are tangent to ``|p| = |C|``
there), so cells near an interior worst operator need a size of order
``sqrt(tol)``, not ``tol``.  Rows that do not pass are split in frequency or
gain; an operator cell whose rows cannot pass at any frequency resolution
is split along the axis that kept them from passing.

Counterexamples and the tolerance
---------------------------------
The candidate pieces come from the exact point sets of the box's vertices
(:func:`analysis.robust._sampled_method`).  When an operator cell does not
pass, the unit-circle crossings of its centre operator are computed from its
polynomial (sign changes of ``Im(a conj(b))`` on a frequency grid, refined
by bisection, each checked ``|a + g b| <= 1e-9 (|a| + |g b|)``); a crossing
inside the candidate piece is a counterexample: the piece is cut there (the
longer side kept, the other dropped: a loss only) and the operator becomes
the piece end's ``worst``.  A piece is returned as ``(lo, hi)`` when
``[lo + tol, hi - tol]`` (``[0, hi - tol]`` at a closed ``k_d = 0``) is proved
for the whole box and ``hi`` is a crossing of the worst operator: the true
robust boundary lies within ``tol`` of ``hi``.

The tolerance is widened only where floating point forces it: next to a
piece end, ``|p|`` on the circle at the end's worst operator is about ``tol
|b|``, and the cell holding that operator cannot pass while this is below
the cell's rounding allowance, however small the cell (the cone with a
3.44 Hz force filter, end tolerance 1e-8: ``|p| = 7.1e-11`` against an
allowance of ``8.2e-10``; every cell at the worst corner stayed undecided,
4000 cells, NOT certified).  Each end is therefore moved in by the
smallest ``tol 2^j`` at which ``|p|`` there is four times the allowance
(:func:`_end_tolerance`, at most ``1e-5``), and the tolerance achieved is
the result's (``StableSet.tolerance`` and the note).  An operator cell that is
still undecided at the smallest size or when the work bound is reached makes
the result NOT certified (its sub-box is reported); it is never called
stable.  Delay ranges are enumerated by the caller.

Modules
-------
The family is built in :mod:`analysis.robust_family` and a cell's zero
exclusion tested in :mod:`analysis.robust_inner`; this module holds the
branch and bound over a candidate piece, its counterexamples and end
tolerance, and the entry points of :mod:`analysis.robust`.  The private names
the other branch and bounds and the tests use stay importable from here.
"""

from __future__ import annotations

import math

import numpy as np

from .robust_family import (_EPS, _Family, NoFamily, _cheb_nodes, _cheb_vander,  # noqa: F401
                            _simplex, _times_u)
from .robust_inner import _GRIDS, _cell_parts, _inner, _refine  # noqa: F401

__all__ = []


#: Operator cells processed per batch.
_BATCH = 32


#: Most operator cells of one certification (bounded work).
_MAX_CELLS = 4000


#: Largest end tolerance in ``k_d`` that the rounding may force
#: (:func:`_end_tolerance`; beyond it the end stays undecided).
_TOL_MAX = 1e-5


#: ``|p|`` at the moved-in end over the cell's rounding allowance
#: (:func:`_end_tolerance`): the rest is left for the cell's own spread.
_ROUND_FACTOR = 4.0


# --------------------------------------------------------------------------
# point crossings (counterexamples)
# --------------------------------------------------------------------------
def _grid(M, K):
    """Frequencies ``[0, pi]`` (M + 1) and ``e^{jkw}`` (M + 1, K), cached."""
    if (M, K) not in _GRIDS:
        w = np.linspace(0.0, math.pi, M + 1)
        _GRIDS[M, K] = (w, np.exp(1j * np.outer(w, np.arange(K))))
    return _GRIDS[M, K]


def _sign_changes(h, w, h_at, steps):
    """The sign changes of ``h`` (P, M + 1) between neighbours of the
    frequency grid ``w`` (M + 1, rad per sample), each refined by ``steps``
    bisections: ``h_at(rows, mid)`` is ``h`` of the operators ``rows`` at
    the frequencies ``mid`` (one each).  Returns ``(rows, lo, hi)``, each
    change's operator row and final bracket (a change where ``h`` only
    touches zero is not found)."""
    rows, ii = np.nonzero(np.sign(h[:, :-1]) * np.sign(h[:, 1:]) < 0)
    lo, hi = w[ii], w[ii + 1]
    hlo = h[rows, ii]
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        hm = h_at(rows, mid)
        same = (hm > 0) == (hlo > 0)
        lo, hlo, hi = np.where(same, mid, lo), np.where(same, hm, hlo), np.where(same, hi, mid)
    return rows, lo, hi


def _point_crossings(a, b, g_lo, g_hi, M=256):
    """Unit-circle crossings of ``a + g b`` with ``g`` in ``[g_lo, g_hi]``.

    ``a``, ``b`` (P, K) descending coefficients of P operators.  Sign
    changes of ``Im(a conj b)`` on a frequency grid, refined by bisection
    (vectorised), and ``z = +-1``; each kept crossing is checked to
    ``|a + g b| <= 1e-9 (|a| + |g b|)``.  Returns a list of ``(g, w, p)``
    sorted by ``g`` (``p`` the operator's row).  A crossing where
    ``Im(a conj b)`` touches zero without a sign change can be missed (this
    is the counterexample search: a miss costs work, never soundness)."""
    a = np.atleast_2d(a)
    b = np.atleast_2d(b)
    P, K = a.shape
    k = np.arange(K)
    w, E = _grid(M, K)
    A, B = np.einsum("pk,wk->pw", a, E), np.einsum("pk,wk->pw", b, E)   # (P, M+1)
    def h_at(rows, mid):
        Em = np.exp(1j * np.outer(mid, k))
        return np.imag((a[rows] * Em).sum(1) * np.conj((b[rows] * Em).sum(1)))

    pi_, lo, hi = _sign_changes(np.imag(A * np.conj(B)), w, h_at, 44)
    wm = np.concatenate([0.5 * (lo + hi), np.zeros(P), np.full(P, math.pi)])
    pm = np.concatenate([pi_, np.arange(P), np.arange(P)])
    Em = np.exp(1j * np.outer(wm, k))
    Am, Bm = (a[pm] * Em).sum(1), (b[pm] * Em).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = -np.real(Am * np.conj(Bm)) / np.abs(Bm) ** 2
    res = np.abs(Am + g * Bm)
    keep = (np.isfinite(g) & (g >= g_lo) & (g <= g_hi)
            & (res <= 1e-9 * (np.abs(Am) + np.abs(g * Bm)) + 1e-300))
    out = sorted(zip(g[keep].tolist(), wm[keep].tolist(), pm[keep].tolist()))
    return out


def _newton_crossing(a, b, g, w, iters=30):
    """The crossing ``a + g b = 0`` near ``(g, w)`` by Newton's method in
    ``(w, g)``; None when it does not converge."""
    K = a.size
    k = np.arange(K)
    for _ in range(iters):
        E = np.exp(1j * k * w)
        A, B = a @ E, b @ E
        F = A + g * B
        dF = (1j * k * (a + g * b)) @ E
        J = np.array([[dF.real, B.real], [dF.imag, B.imag]])
        try:
            step = np.linalg.solve(J, [-F.real, -F.imag])
        except np.linalg.LinAlgError:
            return None
        w, g = w + step[0], g + step[1]
        if abs(step[0]) < 1e-15 and abs(step[1]) < 1e-15 * max(1.0, abs(g)):
            break
    E = np.exp(1j * k * w)
    A, B = a @ E, b @ E
    if not (np.isfinite(g) and abs(A + g * B) <= 1e-10 * (abs(A) + abs(g * B)) + 1e-300):
        return None
    return float(g), float(w)


def _confirm(fam, u, g, w):
    """The crossing near ``(g, w)`` of the operator ``u`` on the full closed
    form (the cells carry the tail as a bound): ``(g, w)`` or None."""
    a, b = fam.at_full(u[None])
    return _newton_crossing(a[0], b[0], g, w)


def _descend(fam, u, g, w, iters=12):
    """Local descent of the crossing gain from the operator ``u`` (scaled):
    projected finite-difference gradient steps on ``[-1, 1]^d``, the
    crossing tracked by Newton's method.  Returns ``(u, g, w)`` of the
    lowest crossing found (a real crossing of that operator)."""
    d = fam.d
    step = 0.05

    def gc(x, g0, w0):
        a, b = fam.at(x[None])
        r = _newton_crossing(a[0], b[0], g0, w0)
        return r

    for _ in range(iters):
        grad = np.zeros(d)
        h = 1e-4
        for i in range(d):
            x = u.copy()
            x[i] = min(1.0, x[i] + h) if x[i] + h <= 1.0 else x[i] - h
            r = gc(x, g, w)
            if r is None:
                return u, g, w
            grad[i] = (r[0] - g) / (x[i] - u[i])
        moved = False
        s = step
        while s > 1e-6:
            x = np.clip(u - s * np.sign(grad) * (np.abs(grad) > 0), -1.0, 1.0)
            if np.array_equal(x, u):
                break
            r = gc(x, g, w)
            if r is not None and r[0] < g:
                u, g, w = x, r[0], r[1]
                moved = True
                break
            s *= 0.5
        if not moved:
            step *= 0.5
            if step < 1e-6:
                break
    return u, g, w


# --------------------------------------------------------------------------
# the certification of one candidate piece
# --------------------------------------------------------------------------
def _g(kd):
    return kd / (1.0 - kd)


def _kd(g):
    return g / (1.0 + g)


def _corners(lo, hi):
    d = lo.size
    bits = np.array(np.meshgrid(*[[0, 1]] * d, indexing="ij")).reshape(d, -1).T
    return np.where(bits == 1, hi, lo)


def _scaled(fam, op):
    """Scaled point ``u`` (d,) of the operator dict ``op`` (None: None)."""
    if op is None or any(a not in op for a in fam.axes):
        return None
    u = np.array([(float(op[a]) - 0.5 * (fam.box[a][0] + fam.box[a][1]))
                  / (0.5 * (fam.box[a][1] - fam.box[a][0])) for a in fam.axes])
    return np.clip(u, -1.0, 1.0)


def _min_modulus(c, k, w0):
    """``min |sum_k c_k e^{jkw}|`` near each of the frequencies ``w0`` (a few
    Gauss-Newton steps on ``|p|^2``; a local minimum, used only to choose the
    end tolerance, never as a proof)."""
    w = np.clip(np.asarray(w0, dtype=float), 0.0, math.pi)
    jk = 1j * k
    for _ in range(4):
        E = np.exp(1j * np.outer(w, k))
        p, dp = E @ c, E @ (jk * c)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(np.abs(dp) > 0, np.real(np.conj(dp) * p) / np.abs(dp) ** 2, 0.0)
        w = np.clip(w - step, 0.0, math.pi)
    return float(np.abs(np.exp(1j * np.outer(w, k)) @ c).min())


def _end_tolerance(fam, op, kd_end, side, tol):
    r"""The tolerance the family's rounding allows at one piece end.

    The end ``kd_end`` is a unit-circle crossing of the operator ``op`` (its
    ``worst``).  The piece is proved from the end moved in by ``t``: there
    ``|p| = |a + g(kd_end -/+ t) b|`` on the circle near the crossing grows
    like ``t |b|``, and the cell of the branch and bound that holds ``op``
    can only pass where ``|p|`` exceeds the cell's rounding allowance ``R_0 =
    r_a + |g| r_b + rnd (1 + |g|)`` (the bounds :func:`_cell_parts` carries:
    the family's coefficient rounding and the evaluation's), however small
    the cell.  So the smallest ``t = tol 2^j`` with ``min |p| >= _ROUND_FACTOR
    R_0`` at that operator is used (at most :data:`_TOL_MAX`): below it the
    end's neighbourhood cannot be decided in floating point (the cause of the
    NOT-certified corners, measured: the cone with a 3.44 Hz filter,
    ``|p| = 7.1e-11`` against ``R_0 = 8.2e-10`` at ``t = 1e-8``).  The choice
    is no proof: the branch and bound proves the piece moved in by ``t``, and
    ``t`` is reported with the result.  Returns ``(t, capped)``."""
    u = _scaled(fam, op)
    if u is None or not (0.0 < kd_end < 1.0):
        return tol, False
    g_end = _g(kd_end)
    a, b = fam.at(u[None])
    h = 1e-9
    Ta, Tb, ea, eb = fam.sub(np.clip(u - h, -1, 1)[None], np.clip(u + h, -1, 1)[None])
    cp = _cell_parts(Ta, Tb, ea, eb, fam.d, fam.k)
    xs = _point_crossings(a, b, g_end * (1 - 1e-6) - 1e-12, g_end * (1 + 1e-6) + 1e-12, M=1024)
    ws = [x[1] for x in xs]
    if not ws:  # the crossing not resolved on the grid: every grid frequency
        ws = list(np.linspace(0.0, math.pi, 1025))
    k = fam.k
    t = tol
    while True:
        kd = kd_end - t if side == "hi" else kd_end + t
        if not (0.0 < kd < 1.0):
            return t, True
        g = _g(kd)
        R0 = float(cp["ra"][0] + abs(g) * cp["rb"][0] + cp["rnd"][0] * (1.0 + abs(g)))
        if _min_modulus(a[0] + g * b[0], k, ws) >= _ROUND_FACTOR * R0:
            return t, False
        if 2 * t > _TOL_MAX:
            return t, True
        t *= 2.0


def certify_piece(fam, lo, hi, lo_closed, worst_lo, worst_hi, tol):
    """Certify the candidate piece ``(lo, hi)`` (in ``k_d``) for the box.

    Each interior end is moved in by ``tol`` or, where the family's rounding
    at the end's worst operator does not allow it, by the larger tolerance
    of :func:`_end_tolerance`.  Returns ``dict(lo, hi, lo_closed, worst_lo,
    worst_hi, certified, undecided, cells, tol_lo, tol_hi, capped)`` or None
    when the piece vanished (narrower than ``2 tol`` after the
    counterexamples)."""
    d = fam.d
    k = fam.k
    undecided = []
    todo_lo, todo_hi = np.full((1, d), -1.0), np.full((1, d), 1.0)
    n_cells = 0
    cache = {}

    def ends():
        # the proved range [a_kd, b_kd]: each interior end moved in by its tolerance
        keys = (("hi", hi, None if worst_hi is None else tuple(sorted(worst_hi.items()))),
                ("lo", lo, None if worst_lo is None else tuple(sorted(worst_lo.items()))))
        out = {}
        for side, end, opk in keys:
            if side == "lo" and lo == 0.0 and lo_closed:
                out[side] = (0.0, False)
                continue
            if (side, end, opk) not in cache:
                cache[side, end, opk] = _end_tolerance(
                    fam, worst_hi if side == "hi" else worst_lo, end, side, tol)
            out[side] = cache[side, end, opk]
        a_kd = 0.0 if (lo == 0.0 and lo_closed) else lo + out["lo"][0]
        return a_kd, hi - out["hi"][0], out

    # counterexample search first: a grid of the box (polynomial crossings),
    # the lowest crossings refined by local descent
    levels = np.linspace(-1.0, 1.0, 5 if d <= 2 else 3)
    pts = np.array(np.meshgrid(*[levels] * d, indexing="ij")).reshape(d, -1).T
    a_kd = 0.0 if (lo == 0.0 and lo_closed) else lo + tol
    b_kd = hi - tol
    if b_kd <= a_kd:
        return None
    a_c, b_c = fam.at(pts)
    xs = _point_crossings(a_c, b_c, _g(a_kd), _g(b_kd))
    seen = set()
    for gx, wx, px in xs:
        if px in seen or len(seen) >= 3:
            continue
        seen.add(px)
        u0, gx, wx = _descend(fam, pts[px].copy(), gx, wx)
        r = _confirm(fam, u0, gx, wx)
        if r is None:
            continue
        gx, wx = r
        if not (_g(a_kd) <= gx <= _g(b_kd)):
            continue
        if _kd(gx) - a_kd >= b_kd - _kd(gx):
            if _kd(gx) < hi:
                hi, worst_hi = _kd(gx), fam.operator(u0)
        elif _kd(gx) > lo:
            lo, worst_lo, lo_closed = _kd(gx), fam.operator(u0), False
        a_kd = 0.0 if (lo == 0.0 and lo_closed) else lo + tol
        b_kd = hi - tol
        if b_kd <= a_kd:
            return None
    while todo_lo.shape[0]:
        a_kd, b_kd, _ = ends()
        if b_kd <= a_kd:
            return None
        g_lo, g_hi = _g(a_kd), _g(b_kd)
        take = min(_BATCH, todo_lo.shape[0])
        clo, chi = todo_lo[:take], todo_hi[:take]
        todo_lo, todo_hi = todo_lo[take:], todo_hi[take:]
        n_cells += take
        Ta, Tb, ea, eb = fam.sub(clo, chi)
        ok, score = _inner(_cell_parts(Ta, Tb, ea, eb, d, k), g_lo, g_hi, k)
        bad = np.nonzero(~ok)[0]
        new_lo, new_hi = [], []
        # counterexamples: the crossings of the failing cells' centres (and
        # of the large ones' corners), one vectorised search per batch
        if bad.size:
            pts = []
            for i in bad:
                ctr = 0.5 * (clo[i] + chi[i])
                p = ctr[None]
                if np.max(chi[i] - clo[i]) >= 0.5:  # large cells: their corners too
                    p = np.vstack([p, _corners(clo[i], chi[i])])
                pts.append(p)
            pts = np.vstack(pts)
            a_c, b_c = fam.at(pts)
            xs = _point_crossings(a_c, b_c, g_lo, g_hi)
            if xs:
                gx, wx, px = xs[0]
                u0, gx, wx = _descend(fam, pts[px].copy(), gx, wx)
                r = _confirm(fam, u0, gx, wx)
                if r is not None and g_lo <= r[0] <= g_hi:
                    gx, wx = r
                    op = fam.operator(u0)
                    # cut the piece at the crossing: keep the longer side
                    if _kd(gx) - a_kd >= b_kd - _kd(gx):
                        hi, worst_hi = _kd(gx), op
                    else:
                        lo, worst_lo, lo_closed = _kd(gx), op, False
        for i in bad:
            _refine(clo[i], chi[i], score[i], n_cells + todo_lo.shape[0] > _MAX_CELLS,
                    undecided, new_lo, new_hi)
        if new_lo:
            todo_lo = np.concatenate([todo_lo, np.array(new_lo)])
            todo_hi = np.concatenate([todo_hi, np.array(new_hi)])
    if hi - lo <= 2 * tol:
        return None
    _, _, used = ends()
    boxes = [{a: (float(fam._phys(i, l[i])), float(fam._phys(i, h[i])))
              for i, a in enumerate(fam.axes)} for l, h in undecided]
    return dict(lo=lo, hi=hi, lo_closed=bool(lo_closed and lo == 0.0), worst_lo=worst_lo,
                worst_hi=worst_hi, certified=not undecided, undecided=boxes,
                cells=n_cells, tol_lo=used["lo"][0], tol_hi=used["hi"][0], capped=bool(used["lo"][1] or used["hi"][1]))


def family(task, user, design, axes, box):
    """The checked polynomial family of the loop over the box: the closed
    form's (:class:`_Family`) or, with the controller's own dynamics, the
    tick model's (:class:`analysis.robust_ctrl._TickFamily`).  Raises
    :class:`NoFamily` (with the reason) when none passes its checks."""
    from symbolic.controller import controller_dynamics

    cls = _Family
    if controller_dynamics(design.get("force_filter_hz"), design.get("virtual_mass", 0.0),
                           design.get("velocity_bandwidth_hz"), task=task).active:
        from .robust_ctrl import _TickFamily as cls   # no closed form: the tick model's
    try:
        fam = cls(task, user, design, axes, box)
    except NoFamily:
        raise
    except ValueError as exc:  # no closed form of this model
        raise NoFamily(str(exc)) from exc
    from .robust_inner import _allowance_derived

    n_alpha = fam.Ca.shape[0]
    if not _allowance_derived(len(fam.k), fam.d, n_alpha):  # refused before any cell
        raise NoFamily(f"the evaluation's rounding allowance is not derived for "
                       f"K={len(fam.k)}, d={fam.d}, {n_alpha} Chebyshev terms "
                       f"(analysis.robust_inner._cell_parts)")
    return fam


def lifted_method(task, user, design, axes, box, tol):
    """Robust pieces of the lifted loop over one box (one delay value).

    The candidates are the exact point sets of the box's vertices
    (:func:`analysis.robust._sampled_method`), each certified by
    :func:`certify_piece`.  Returns ``(pieces, certified, info, dt)``:
    piece dicts as :mod:`analysis.robust` uses them, whether every piece is
    proved, ``info`` (``cells``, ``undecided`` sub-boxes, ``operators``) and
    the frame period.  Raises :class:`NoFamily` when the loop has no
    checked polynomial family (the caller falls back to sampling)."""
    from .robust import _sampled_method

    fam = family(task, user, design, axes, box)
    cand, nops, dt = _sampled_method(task, user, design, axes, box, n_grid=2)
    out, ok, undecided, cells, used, capped = [], True, [], 0, tol, False
    for p in cand:
        r = certify_piece(fam, p["lo"], p["hi"], bool(p["lo_closed"]), p["worst_lo"],
                          p["worst_hi"], tol)
        if r is None:
            continue
        cells += r["cells"]
        ok &= r["certified"]
        undecided += r["undecided"]
        used = max(used, r["tol_lo"], r["tol_hi"])
        capped |= r["capped"] and not r["certified"]
        wl = None if r["worst_lo"] is None else {a: float(v) for a, v in r["worst_lo"].items()}
        wh = None if r["worst_hi"] is None else {a: float(v) for a, v in r["worst_hi"].items()}
        out.append(dict(lo=r["lo"], hi=r["hi"], lo_closed=r["lo_closed"], worst_lo=wl,
                        worst_hi=wh))
    return out, bool(ok), dict(cells=cells, undecided=undecided, operators=nops,
                               source=fam.source, tol=used, capped=capped), dt


def lifted_delays(task, user, design, axes, box, delays, tol):
    """Robust pieces of the lifted loop over the box for EVERY enumerated
    human delay (whole servo ticks: a delay range of a discrete-time loop is
    a finite set, each value its own polynomial family).

    The candidates are the intersection, over the delays, of the exact
    point sets of each delay's box vertices; each piece of it is then
    certified by :func:`certify_piece` with every delay's family in turn,
    the delay whose vertices set the piece's end first (a counterexample
    of any delay cuts the piece for all; a piece proved for a delay stays
    proved for the smaller piece after a later cut).  A delay whose own
    boundary lies far from the common piece's ends is decided with few
    cells: only the delays near the binding end need fine cells (measured:
    :mod:`paper_figs` README).  Returns ``(pieces, certified, info, dt)``
    as :func:`lifted_method` (``info["delays"]`` the number enumerated;
    each ``worst`` operator carries its ``human_delay``).  Raises
    :class:`NoFamily` when a delay's loop has no checked family."""
    from .robust import _intersect, _sampled_method

    fams, cand, nops, dt, source = [], None, 0, math.nan, None
    for delay in delays:
        dsg = dict(design, human_delay=delay)
        fam = family(task, user, dsg, axes, box)
        pcs, n, dt = _sampled_method(task, user, dsg, axes, box, n_grid=2)
        nops += n
        for p in pcs:
            for key in ("worst_lo", "worst_hi"):
                if p[key] is not None:
                    p[key] = dict(p[key], human_delay=delay)
        cand = pcs if cand is None else _intersect(cand, pcs)
        fams.append((delay, fam))
        source = fam.source
    ok, undecided, cells, per_delay, used, capped = True, [], 0, [], tol, False
    out = []
    for p in cand:
        lo, hi, lc, wl, wh = p["lo"], p["hi"], bool(p["lo_closed"]), p["worst_lo"], p["worst_hi"]
        # the delay that sets the piece's upper end first (its counterexamples cut early)
        first = [i for i, (dl, _) in enumerate(fams) if wh is not None
                 and wh.get("human_delay") == dl]
        order = first + [i for i in range(len(fams)) if i not in first]
        alive = True
        for i in order:
            delay, fam = fams[i]
            r = certify_piece(fam, lo, hi, lc, wl, wh, tol)
            if r is None:
                alive = False
                break
            cells += r["cells"]
            per_delay.append(r["cells"])
            used = max(used, r["tol_lo"], r["tol_hi"])
            capped |= r["capped"] and not r["certified"]
            ok &= r["certified"]
            undecided += [dict(b, human_delay=(delay, delay)) for b in r["undecided"]]
            for end, key in (("lo", "worst_lo"), ("hi", "worst_hi")):
                w = r[key]
                if w is not None and "human_delay" not in w:   # found with this delay
                    r[key] = dict(w, human_delay=delay)
            lo, hi, lc, wl, wh = r["lo"], r["hi"], r["lo_closed"], r["worst_lo"], r["worst_hi"]
        if not alive:
            continue
        wl = None if wl is None else {a: float(v) for a, v in wl.items()}
        wh = None if wh is None else {a: float(v) for a, v in wh.items()}
        out.append(dict(lo=lo, hi=hi, lo_closed=lc, worst_lo=wl, worst_hi=wh))
    return out, bool(ok), dict(cells=cells, undecided=undecided, operators=nops,
                               source=source, delays=len(fams), tol=used, capped=capped,
                               max_cells_per_delay=max(per_delay, default=0)), dt


def describe(certified, info, tol):
    """The note of a branch-and-bound result (what is proved, what is not)."""
    used = max(tol, info.get("tol", tol))
    moved = (f"{used:g}" if used <= tol else
             f"{used:g} (asked {tol:g}: the family's rounding allowance at the worst "
             f"operator exceeds |p| there within {tol:g} of the crossing, so the end is "
             f"proved as close as the rounding allows)")
    if certified:
        return (f"certified for every operator in the box: zero exclusion by branch and "
                f"bound ({info['cells']} operator cells; Chebyshev enclosures of the "
                f"characteristic polynomial, exact in the operator, from "
                f"{info.get('source', _Family.source)}; zonotopes on the unit circle); "
                f"each piece "
                f"is proved from its ends moved in by {moved}, and its interior ends are "
                f"unit-circle crossings of the worst operator found (the robust boundary lies "
                f"within {used:g} of them); a stable window above a counterexample inside a "
                f"candidate piece is dropped (a loss only)")
    und = info["undecided"]
    show = "; ".join(", ".join(f"{a} {lo:.6g}:{hi:.6g}" for a, (lo, hi) in b.items())
                     for b in und[:3])
    return (f"NOT certified: branch and bound left {len(und)} operator sub-box(es) "
            f"undecided at its work bound ({show}{'; ...' if len(und) > 3 else ''})"
            + ("; the family's rounding at a worst operator exceeds |p| even with the end "
               f"moved in by {_TOL_MAX:g}" if info.get("capped") else "") + "; "
            "the pieces are an upper bound of the robust set (the worst operators found "
            "are real counterexamples), nothing inside is proved for those sub-boxes")
