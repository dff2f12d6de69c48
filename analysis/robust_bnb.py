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
points per axis (``scipy.fft.dctn``), kept on the total-degree simplex (the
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
"""

from __future__ import annotations

import math

import numpy as np

__all__ = []

#: Operator cells processed per batch.
_BATCH = 32

#: Initial frequency cells on [0, pi].
_W0 = 128

#: Most inner (frequency x gain) refinement levels per operator cell.
_INNER_LEVELS = 24

#: Most inner cells per operator cell before the operator cell is split.
_INNER_MAX = 4096

#: Most operator cells of one certification (bounded work).
_MAX_CELLS = 4000

#: Smallest operator cell (relative to the box) before it is undecided.
_MIN_CELL = 1e-7

#: Largest end tolerance in ``k_d`` that the rounding may force
#: (:func:`_end_tolerance`; beyond it the end stays undecided).
_TOL_MAX = 1e-5

#: ``|p|`` at the moved-in end over the cell's rounding allowance
#: (:func:`_end_tolerance`): the rest is left for the cell's own spread.
_ROUND_FACTOR = 4.0

#: Largest tensor grid (points) of the interpolation.
_MAX_NODES = 40000

#: Unit roundoff.
_EPS = np.finfo(float).eps

#: Coefficients (descending) whose absolute sums over the box from here on
#: stay below this are bounded as one remainder, not carried in the cells.
_TAIL = 1e-13


class NoFamily(ValueError):
    """The loop has no checked polynomial family (the caller falls back)."""


# --------------------------------------------------------------------------
# the family: coefficients of a(q), b(q) as Chebyshev tensors on the box
# --------------------------------------------------------------------------
def _coefficients(task, user, design, ops, k_d):
    """Lifted coefficients (descending) and absolute rounding bounds at
    operator arrays ``ops`` (dict of equal-shape arrays) and scalar ``k_d``.

    Uses the closed form of :func:`symbolic.plants._lifted_coefficients`
    with array-valued arm terms (the public function takes scalar arms)."""
    from symbolic import plants as P

    d = dict(design)
    shape = np.broadcast_shapes(*(np.shape(v) for v in ops.values())) if ops else ()
    T = float(d["servo_period"])
    get = {k: np.broadcast_to(np.asarray(ops.get(k, d.get(k, 0.0)), dtype=float), shape)
           for k in ("arm_mass", "arm_damping", "arm_stiffness", "human_gain")}
    r2 = float(d.get("lever_arm", 0.1)) ** 2 if task == "rcm" else 1.0
    M, B, K = get["arm_mass"], get["arm_damping"], get["arm_stiffness"]
    arm_on = bool(np.any(M) or np.any(B) or np.any(K))
    p, shp, st, T, _ = P._validate(
        task, user, d["c"], d["c_tau"], k_d, d["force"], get["human_gain"],
        d["error_scale"], T, d["servo_delay"], d.get("sensor_period"),
        d["sensor_latency"], d.get("human_delay", 0.0), arm=arm_on)
    if user != "human":
        raise NoFamily("no operator")
    _, bm, bh = P._coefficients(task, user, p, shp)
    Ta = -T * p["error_scale"] * bm
    km, kh = P._rotation(task, user, p, shp, st, T)
    if km is None:
        km = np.ones(st.sensor_ticks)
    if kh is None:
        kh = np.ones(())
    Th = T * p["human_gain"] * bh * kh
    arm_T = None
    if arm_on:
        cs = (r2 * (M / T**2 + B / T + K), -r2 * (2.0 * M / T**2 + B / T), r2 * M / T**2)
        arm_T = tuple(T * bh * kh * ci for ci in cs)
    if st.sensor_ticks == 1:  # the tick-rate closed form (symbolic.plants._structure_from)
        n, m, L, dh = st.n_states, st.error_line, st.latency_frames, st.human_delay_ticks
        coef = np.zeros(shp + (n + 1,))
        coef[..., 0], coef[..., 1] = 1.0, -1.0
        coef[..., n - (m - L)] += Ta * km[..., 0]
        coef[..., n - (m - dh)] += Th
        for j, ci in enumerate(arm_T or ()):
            coef[..., n - (m - j)] += ci
        return coef, 8 * _EPS * (np.abs(coef) + np.abs(Ta * km[..., 0])[..., None]
                                 + np.abs(Th)[..., None]), st
    coef, rel = P._lifted_coefficients(st, Ta, Th, km, arm_T, shp)
    with np.errstate(invalid="ignore"):
        err = rel * np.abs(coef)
    bad = ~np.isfinite(err)
    if np.any(bad):  # a cancelled sum: bound it by the largest term of that power
        err = np.where(bad, 64 * _EPS * np.max(np.abs(coef), axis=tuple(range(coef.ndim - 1)),
                                               keepdims=True) + 1e-300, err)
    return coef, err, st


def _cheb_nodes(n1):
    return np.cos(np.pi * (np.arange(n1) + 0.5) / n1)


def _dct_coefficients(vals, d):
    """Chebyshev coefficients over the first ``d`` axes (first-kind nodes)."""
    from scipy.fft import dctn

    n1 = vals.shape[0]
    c = dctn(vals, type=2, axes=tuple(range(d))) / n1 ** d
    for ax in range(d):
        sl = [slice(None)] * c.ndim
        sl[ax] = 0
        c[tuple(sl)] *= 0.5
    return c


def _cheb_vander(x, n1):
    """``T_m(x)`` for m < n1, shape ``x.shape + (n1,)``."""
    x = np.asarray(x, dtype=float)
    out = np.empty(x.shape + (n1,))
    out[..., 0] = 1.0
    if n1 > 1:
        out[..., 1] = x
    for m in range(2, n1):
        out[..., m] = 2 * x * out[..., m - 1] - out[..., m - 2]
    return out


def _sub_matrices(a, b, n1):
    """``M[c, n, m]`` with ``T_n(a_c + b_c u) = sum_m M[c, n, m] T_m(u)``
    (exact for polynomials of degree < n1), for arrays ``a``, ``b`` (C,)."""
    from scipy.fft import dct

    x = _cheb_nodes(n1)
    V = _cheb_vander(a[:, None] + b[:, None] * x[None], n1)   # (C, node, n)
    c = dct(V, type=2, axis=1) / n1                            # (C, m, n)
    c[:, 0] *= 0.5
    return np.swapaxes(c, 1, 2)


_SIMPLICES = {}


def _simplex(n1, d):
    """The multi-indices of total degree at most ``N = n1 - 1`` in ``d``
    variables, and the index maps the packed tensors use (cached).

    Returns a dict: ``deg`` (S, d) ordered by total degree (the constant
    first, then the linear terms), ``flat`` their indices in the dense
    ``(n1,) * d`` tensor, ``sub[i] = (src, n, m, starts)`` the change of
    variables along axis ``i`` (``new[q] = sum M[n, m] old[src]`` over the
    run of pairs starting at ``starts[q]``, ``m = deg[q, i] <= n``) and
    ``up[i] = (src1, dst1, w1, src2, dst2)`` the product by ``u_i``
    (``u T_0 = T_1``, ``u T_n = (T_{n+1} + T_{n-1}) / 2``) for the terms
    below the top degree."""
    key = (n1, d)
    if key in _SIMPLICES:
        return _SIMPLICES[key]
    N = n1 - 1
    full = np.indices((n1,) * d).reshape(d, -1).T
    deg = full[full.sum(axis=1) <= N]
    deg = deg[np.lexsort(tuple(deg[:, ::-1].T) + (deg.sum(axis=1),))]
    shape = (n1,) * d
    flat = np.ravel_multi_index(tuple(deg.T), shape)
    pos = np.full(n1 ** d, -1, dtype=np.int64)
    pos[flat] = np.arange(deg.shape[0])
    tot = deg.sum(axis=1)
    sub, up = [], []
    for i in range(d):
        src, nn, mm, starts = [], [], [], []
        for q, al in enumerate(deg):
            starts.append(len(src))
            b = al.copy()
            for n in range(al[i], al[i] + N - int(tot[q]) + 1):
                b[i] = n
                src.append(pos[np.ravel_multi_index(tuple(b), shape)])
                nn.append(n)
                mm.append(al[i])
        sub.append(tuple(np.array(x, dtype=np.int64) for x in (src, nn, mm, starts)))
        low = np.nonzero(tot < N)[0]
        e = np.zeros(d, dtype=np.int64)
        e[i] = 1
        dst1 = pos[np.ravel_multi_index(tuple((deg[low] + e).T), shape)]
        w1 = np.where(deg[low, i] == 0, 1.0, 0.5)
        hasi = np.nonzero(deg[:, i] >= 1)[0]
        dst2 = pos[np.ravel_multi_index(tuple((deg[hasi] - e).T), shape)]
        up.append((low, dst1, w1, hasi, dst2))
    out = dict(deg=deg, flat=flat, sub=sub, up=up)
    _SIMPLICES[key] = out
    _SIMPLICES["S", deg.shape[0], d] = out
    return out


def _simplex_of(S, d):
    """The :func:`_simplex` with ``S`` terms in ``d`` variables."""
    key = ("S", S, d)
    if key not in _SIMPLICES:
        n1 = 1
        while math.comb(n1 - 1 + d, d) < S:
            n1 += 1
        if math.comb(n1 - 1 + d, d) != S:
            raise ValueError(f"{S} terms is no total-degree simplex in {d} variables")
        _simplex(n1, d)
    return _SIMPLICES[key]


def _times_u(F, sx, i):
    """The packed Chebyshev tensor ``F`` (S, ...) times ``u_i`` (``F`` of total
    degree below the top)."""
    src1, dst1, w1, src2, dst2 = sx["up"][i]
    G = np.zeros_like(F)
    G[dst1] = w1.reshape((-1,) + (1,) * (F.ndim - 1)) * F[src1]
    G[dst2] += 0.5 * F[src2]
    return G


class _Family:
    """``p(z; g, u) = a(u) + g b(u)`` on the box ``u in [-1, 1]^d``."""

    #: What the coefficients at the nodes come from (the notes say it).
    source = "the closed form of symbolic.plants._lifted_coefficients"

    def __init__(self, task, user, design, axes, box):
        self.task, self.user, self.design = task, user, dict(design)
        self.axes, self.box = tuple(axes), {a: tuple(map(float, box[a])) for a in axes}
        d = len(axes)
        st = self._structure()
        N = st.sensor_ticks
        n1 = N + 1
        self.d, self.n1, self.N = d, n1, N
        Ca, Cb, ea, eb = self._chebyshev()
        self.K = Ca.shape[-1]
        self.k = np.arange(self.K, dtype=float)      # descending index: z^(n - k)
        # the tail of tiny coefficients (the long delay line's): bounded over
        # the whole box by its absolute Chebyshev sums, kept out of the cells
        bound_a = np.abs(Ca).sum(axis=0) + ea
        bound_b = np.abs(Cb).sum(axis=0) + eb
        tail = np.cumsum((bound_a + bound_b)[::-1])[::-1]   # sum over k' >= k
        keep = int(np.argmax(tail <= _TAIL)) if np.any(tail <= _TAIL) else self.K
        keep = max(keep, 2)
        self.tail_a = float(bound_a[keep:].sum())
        self.tail_b = float(bound_b[keep:].sum())
        self.Ca, self.Cb = Ca[..., :keep], Cb[..., :keep]
        self.ea, self.eb = ea[:keep], eb[:keep]
        self.k = self.k[:keep]
        self.K_full = self.K
        self.st = st
        self._check()

    def _chebyshev(self):
        """Chebyshev coefficients of ``a`` and ``b`` on the box, packed on the
        total-degree simplex (:func:`_simplex`): ``(Ca, Cb, ea, eb)``, ``Ca``
        (S, K) descending powers, ``ea`` (K,) a bound of the error at any
        operator of the box.

        Interpolation on the ``(N + 1)^d`` tensor grid of Chebyshev nodes
        (exact for degree ``N`` per axis), its error bounded by the Lebesgue
        constant times the nodes' rounding; the coefficients of total degree
        above ``N`` vanish for the lifted family (a sum of products of ``N``
        values of the tick polynomial, affine in the operator), so their
        computed values are rounding and their absolute sums join the bound
        (never dropped unbounded)."""
        n1, d = self.n1, self.d
        if n1 ** d > _MAX_NODES:
            raise NoFamily(f"{n1}^{d} interpolation nodes (over {_MAX_NODES})")
        x = _cheb_nodes(n1)
        grids = np.meshgrid(*[self._phys(i, x) for i in range(d)], indexing="ij")
        ops = dict(zip(self.axes, grids))
        a, b, ea, eb = self._node_values(ops)
        K = a.shape[-1]
        lam = (2.0 / math.pi * math.log(n1) + 1.0) ** d  # Lebesgue constant bound
        rnd = 4 * n1 ** d * _EPS
        Ca = _dct_coefficients(a, d).reshape(-1, K)
        Cb = _dct_coefficients(b, d).reshape(-1, K)
        red = tuple(range(d))
        ea = lam * (ea.max(axis=red) + rnd * np.abs(a).max(axis=red))
        eb = lam * (eb.max(axis=red) + rnd * np.abs(b).max(axis=red))
        flat = _simplex(n1, d)["flat"]
        out = np.ones(n1 ** d, dtype=bool)
        out[flat] = False
        ea = ea + np.abs(Ca[out]).sum(axis=0)
        eb = eb + np.abs(Cb[out]).sum(axis=0)
        return Ca[flat], Cb[flat], ea, eb

    def _structure(self):
        """The loop's timing structure (refuses what the closed form lacks)."""
        from symbolic.controller import controller_dynamics

        design = self.design
        if controller_dynamics(design.get("force_filter_hz"), design.get("virtual_mass", 0.0),
                               design.get("velocity_bandwidth_hz"), task=self.task).active:
            raise NoFamily("no closed form with the controller's own dynamics")
        return _coefficients(self.task, self.user, design,
                             {a: np.asarray(self.box[a][0]) for a in self.axes}, 0.0)[2]

    def _node_values(self, ops):
        """``(a, b, ea, eb)``: descending coefficients of ``a`` and ``b`` at
        the operator arrays ``ops`` and absolute bounds of their rounding."""
        a, ea, _ = _coefficients(self.task, self.user, self.design, ops, 0.0)
        c1, e1, _ = _coefficients(self.task, self.user, self.design, ops, 0.5)   # g = 1
        return a, c1 - a, ea, ea + e1 + 2 * _EPS * np.abs(c1)

    # scaled u in [-1, 1] -> physical value on axis i
    def _phys(self, i, u):
        lo, hi = self.box[self.axes[i]]
        return 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.asarray(u)

    def operator(self, u):
        return {a: float(self._phys(i, u[i])) for i, a in enumerate(self.axes)}

    def at(self, u):
        """``a``, ``b`` (descending) at scaled points ``u`` (P, d)."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        deg = _simplex(self.n1, self.d)["deg"]
        W = np.ones((u.shape[0], deg.shape[0]))
        for i in range(self.d):
            W *= _cheb_vander(u[:, i], self.n1)[:, deg[:, i]]
        return W @ self.Ca, W @ self.Cb

    def at_full(self, u):
        """:meth:`at` with the tail's coefficients from the closed form."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        A, B = self.at(u)
        if A.shape[-1] == self.K_full:
            return A, B
        ops = {a: self._phys(i, u[:, i]) for i, a in enumerate(self.axes)}
        a, b, _, _ = self._node_values(ops)
        return a, b

    def _check(self):
        """The interpolant against the closed form at random operators (a
        misfit: not a polynomial of degree N per axis, no certificate)."""
        rng = np.random.default_rng(20261217)
        u = rng.uniform(-1, 1, size=(3, self.d))
        a, b = self.at(u)
        K = a.shape[-1]
        for row, ai, bi in zip(u, a, b):
            op = self.operator(row)
            kw = {**self.design, **op}
            for kd in (0.0, 0.3):
                g = kd / (1.0 - kd)
                ref, rerr = self._reference(kw, kd)
                mine = ai + g * bi
                if ref.shape[-1] != self.K_full:
                    raise NoFamily("state count differs across the box")
                scale = np.abs(ref[:K]) + np.abs(ai) + g * np.abs(bi) + 1e-300
                tolk = 1e-9 * np.max(scale) + 1e3 * (self.ea + g * self.eb) + rerr
                if np.any(np.abs(ref[:K] - mine) > np.maximum(tolk, 1e-9 * scale)):
                    raise NoFamily(f"the interpolated family misses {self._ref_name}")
                if np.abs(ref[K:]).sum() > self.tail_a + g * self.tail_b + \
                        rerr * (self.K_full - K) + 1e-300:
                    raise NoFamily(f"the tail bound misses {self._ref_name}")

    _ref_name = "the closed form"

    def _reference(self, kw, kd):
        """Independent coefficients at one operator and ``k_d`` and their
        absolute error (0: the closed form, whose rounding the check allows)."""
        from symbolic.plants import characteristic_coefficients

        return characteristic_coefficients(self.task, self.user, k_d=kd, method="structure",
                                           **kw), 0.0

    def sub(self, lo, hi):
        """Chebyshev tensors of cells ``[lo, hi]`` (scaled, (C, d)):
        ``(Ca, Cb, ea, eb)`` with the rounding of the change of variables
        (packed on the total-degree simplex, (C, S, K): an affine change of
        each variable keeps the total degree)."""
        C = lo.shape[0]
        sx = _simplex(self.n1, self.d)
        Ta = np.broadcast_to(self.Ca, (C,) + self.Ca.shape)
        Tb = np.broadcast_to(self.Cb, (C,) + self.Cb.shape)
        grow = np.ones(C)
        for i in range(self.d):
            ctr, rad = 0.5 * (lo[:, i] + hi[:, i]), 0.5 * (hi[:, i] - lo[:, i])
            Ms = _sub_matrices(ctr, rad, self.n1)        # (C, n, m)
            src, nn, mm, starts = sx["sub"][i]
            W = Ms[:, nn, mm][:, :, None]                # (C, pairs, 1)
            Ta = np.add.reduceat(W * Ta[:, src], starts, axis=1)
            Tb = np.add.reduceat(W * Tb[:, src], starts, axis=1)
            grow *= 1.0 + np.abs(Ms).sum(axis=2).max(axis=1)
        rnd = (4 * self.n1 * self.d * _EPS * grow)[:, None]
        ea = self.ea[None] + rnd * np.abs(self.Ca).sum(axis=0)[None]
        eb = self.eb[None] + rnd * np.abs(self.Cb).sum(axis=0)[None]
        # the tail's bound rides on the first rounding term (only their sum is used)
        ea[:, 0] += self.tail_a
        eb[:, 0] += self.tail_b
        return Ta, Tb, ea, eb


#: Nonlinear Chebyshev terms per operator cell kept frequency-coherent (the
#: rest enter the remainder by their absolute sums).
_COHERENT = 16


def _cell_parts(Ta, Tb, ea, eb, d, k):
    """The Chebyshev terms of a batch of operator cells, stacked.

    Returns a dict of arrays over the cells (first axis): ``a0, b0`` (C, K)
    the constant terms, ``al, bl`` (C, d, K) the linear ones, ``an, bn``
    (C, S, K) the largest nonlinear ones (kept coherent in frequency), the
    absolute sums of the rest ``ra, rb`` (plus the rounding bounds), ``ka,
    kb`` = ``sum_{alpha != 0} sum_k k |c|`` (the frequency Lipschitz sums),
    ``k2a, k2b`` = ``sum_k k^2 |c_0|``, ``k1b0`` = ``sum_k k |b_0|``,
    ``babs`` a bound of ``|b(e^{jw}; u)|`` over the cell and every ``w``,
    ``rnd`` a rounding allowance of the evaluation and ``mass`` (C, d) the
    nonlinear mass per axis (the split rule)."""
    C, K = Ta.shape[0], Ta.shape[-1]
    deg = _simplex_of(Ta.shape[1], d)["deg"]               # (nalpha, d)
    tot = deg.sum(axis=1)
    i0 = int(np.nonzero(tot == 0)[0][0])
    il = [int(np.nonzero((tot == 1) & (deg[:, i] == 1))[0][0]) for i in range(d)]
    inl = np.nonzero(tot >= 2)[0]
    A = Ta.reshape(C, -1, K)
    B = Tb.reshape(C, -1, K)
    An, Bn = A[:, inl], B[:, inl]
    absA, absB = np.abs(An).sum(2), np.abs(Bn).sum(2)      # (C, nnl)
    m = absA + absB
    S = min(_COHERENT, inl.size)
    order = np.argsort(-m, axis=1)
    keep, rest = order[:, :S], order[:, S:]
    r = np.arange(C)[:, None]
    ra = np.take_along_axis(absA, rest, 1).sum(1) + ea.sum(1)
    rb = np.take_along_axis(absB, rest, 1).sum(1) + eb.sum(1)
    aA, aB = np.abs(A), np.abs(B)
    tot_abs = aA.sum((1, 2)) + aB.sum((1, 2))
    mass = np.stack([(m * (deg[inl, i] >= 1)).sum(1) for i in range(d)], axis=1)
    return dict(
        a0=A[:, i0], b0=B[:, i0], al=A[:, il], bl=B[:, il],
        an=An[r, keep], bn=Bn[r, keep], ra=ra, rb=rb,
        ka=(aA * k).sum((1, 2)) - (aA[:, i0] * k).sum(1),
        kb=(aB * k).sum((1, 2)) - (aB[:, i0] * k).sum(1),
        k2a=(aA[:, i0] * k * k).sum(1), k2b=(aB[:, i0] * k * k).sum(1),
        k1b0=(aB[:, i0] * k).sum(1), babs=aB.sum((1, 2)) + eb.sum(1),
        rnd=32 * K * _EPS * tot_abs * (1.0 + k.max()), mass=mass)


# --------------------------------------------------------------------------
# the inner test (frequency x gain) for one operator cell
# --------------------------------------------------------------------------
def _directions(C, gens):
    """Trial unit directions (R, J) for a zonotope ``C + sum [-1, 1] gens``:
    ``C``, the normals of the generators, the nearest-vertex iterates."""
    dirs = [C]
    for j in range(gens.shape[1]):
        dirs += [1j * gens[:, j], -1j * gens[:, j]]
    v = C
    for _ in range(3):
        s = np.sign(np.real(np.conj(v)[:, None] * gens))
        v = C - (s * gens).sum(axis=1)
        dirs.append(v)
    return dirs


def _support_gap(D, C, gens, R):
    """``Re(v* C) - sum_j |Re(v* gens_j)| - R`` for directions ``D`` (R, J)."""
    return (np.real(np.conj(D) * C[:, None])
            - np.abs(np.real(np.conj(D)[:, :, None] * gens[:, None, :])).sum(axis=2)
            - R[:, None])


def _grid_mid(W, K):
    """``e^{jkw}`` at the centres of W equal cells of [0, pi], cached."""
    key = ("mid", W, K)
    if key not in _GRIDS:
        w = (np.arange(W) + 0.5) * math.pi / W
        _GRIDS[key] = np.exp(1j * np.outer(w, np.arange(K)))
    return _GRIDS[key]


def _refine(lo, hi, score, full, undecided, new_lo, new_hi, *, min_cell=_MIN_CELL,
            aspect=None):
    """Bisect an open cell ``[lo, hi]`` (unit coordinates, 1-D arrays) across
    its highest-``score`` axis, appending the halves to ``new_lo``/``new_hi``;
    or set it aside in ``undecided`` when no side is wider than ``min_cell``
    or the work bound is reached (``full``).  With ``aspect``, an axis
    narrower than ``1/aspect`` of the widest is not cut (the widest is)."""
    width = hi - lo
    if np.max(width) <= min_cell or full:
        undecided.append((lo.copy(), hi.copy()))
        return
    ax = int(np.argmax(score))
    if aspect is not None and width[ax] < width.max() / aspect:
        ax = int(np.argmax(width))
    mid = 0.5 * (lo[ax] + hi[ax])
    l1, h1, l2, h2 = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    h1[ax] = l2[ax] = mid
    new_lo += [l1, l2]
    new_hi += [h1, h2]


def _inner(cp, g_lo, g_hi, k, gain=None):
    r"""Zero exclusion on ``[0, pi] x [g_lo, g_hi]`` for a batch of operator cells.

    Rows are frequency x gain cells ``(w_c +- r_w) x [g_1, g_2]`` of one
    operator cell.  For a fixed gain ``g`` the polynomial is
    ``sum_alpha T_alpha(u) c_alpha(w)`` with ``c_alpha(w) = sum_k (a_{alpha,k}
    + g b_{alpha,k}) e^{jkw}``, so on the row it lies in the zonotope ``c_0 +
    r_w c_0' s + sum_i c_{e_i} u_i`` (``s, u_i`` in [-1, 1]) plus a disc of
    radius

    .. math::

        R = \sum_{|\alpha| \ge 2} |c_\alpha(w_c)|
          + r_w \sum_{\alpha \ne 0} \sum_k k |a + g b|
          + \tfrac{r_w^2}{2} \sum_k k^2 |a_0 + g b_0|
          + \text{rest} + \text{rounding}

    (``|T_alpha| <= 1``, ``|e^{jx} - 1 - jx| <= x^2/2``; the largest
    nonlinear terms at the row's ``w_c``, the others by absolute sums).
    Being affine in ``g``, the polynomial on the row lies in the convex hull
    of the sets at ``g_1`` and ``g_2``: one direction ``v`` with
    ``Re(v* x) > 0`` on both excludes zero from the whole row.  Rows that
    do not pass are split in frequency (a set at one gain fails but perfect
    frequency resolution would close its deficit), in gain (each set passes
    alone), or their operator cell is given up for splitting.  Returns
    ``(ok, score)`` per cell: the proof, and the split score per axis.

    ``gain`` (optional) replaces the real gain interval by a path of complex
    gains (:mod:`analysis.robust_rotation`): ``gain.init(w, rw)`` the
    parameter interval of each initial row, ``gain.ends(t1, t2, w, rw)`` the
    complex gains at its ends and the largest distance ``sag`` of the path
    from their chord (added as ``sag`` times a bound of ``|b|`` on the row
    to both sets), and
    ``gain.clip(w, rw, t1, t2)`` the rows' intervals after a frequency split
    and which rows remain needed, ``gain.w_first(w, rw, t1, t2)`` the rows
    whose arc ends where ``w`` sets it (never given up: a split moves that
    end) and those to split in frequency first."""
    C, d = cp["al"].shape[0], cp["al"].shape[1]
    W = _W0
    rw0 = 0.5 * math.pi / W
    wg = (np.arange(W) + 0.5) * 2 * rw0
    cell = np.repeat(np.arange(C), W)
    w = np.tile(wg, C)
    rw = np.full(cell.size, rw0)
    if gain is None:
        g1 = np.full(cell.size, float(g_lo))
        g2 = np.full(cell.size, float(g_hi))
    else:
        g1, g2 = gain.init(w, rw)
    Ad = np.concatenate([cp["a0"][:, None], cp["al"], cp["an"]], axis=1)   # (C, s, K)
    Bd = np.concatenate([cp["b0"][:, None], cp["bl"], cp["bn"]], axis=1)
    jk = 1j * k
    ja0, jb0 = jk * cp["a0"], jk * cp["b0"]
    ok = np.ones(C, dtype=bool)
    score = np.zeros((C, d))
    count = np.zeros(C, dtype=np.int64)
    for level in range(_INNER_LEVELS + 1):
        if cell.size == 0:
            break
        np.add.at(count, cell, 1)
        if level == 0:
            E0 = _grid_mid(W, k.size)
            FA = np.einsum("wk,csk->cws", E0, Ad).reshape(C * W, -1)
            FB = np.einsum("wk,csk->cws", E0, Bd).reshape(C * W, -1)
            dA = np.einsum("wk,ck->cw", E0, ja0).reshape(-1)
            dB = np.einsum("wk,ck->cw", E0, jb0).reshape(-1)
        else:
            E0 = np.exp(1j * np.outer(w, k))                        # (R, K)
            FA = np.einsum("rk,rsk->rs", E0, Ad[cell])
            FB = np.einsum("rk,rsk->rs", E0, Bd[cell])
            dA = np.einsum("rk,rk->r", E0, ja0[cell])
            dB = np.einsum("rk,rk->r", E0, jb0[cell])
        sets = []
        if gain is None:
            ends, sag = (g1, g2), 0.0
        else:
            *ends, sag = gain.ends(g1, g2, w, rw)   # 2 gains (an arc) or 3 (a sector)
            # |b(e^{jw}; u)| on the row: its terms at w_c, the rest, and the
            # frequency Lipschitz sums
            b_row = (np.abs(FB).sum(axis=1) + cp["rb"][cell]
                     + rw * (cp["kb"][cell] + cp["k1b0"][cell]) + cp["rnd"][cell])
            sag = sag * np.minimum(b_row, cp["babs"][cell])
        for g in ends:
            F = FA + g[:, None] * FB
            ag = np.abs(g)
            gens = np.concatenate([(rw * (dA + g * dB))[:, None], F[:, 1:1 + d]], axis=1)
            R_w = (rw * (cp["ka"][cell] + ag * cp["kb"][cell])
                   + 0.5 * rw * rw * (cp["k2a"][cell] + ag * cp["k2b"][cell]))
            R = (np.abs(F[:, 1 + d:]).sum(axis=1) + cp["ra"][cell] + ag * cp["rb"][cell]
                 + R_w + cp["rnd"][cell] * (1.0 + ag) + sag)
            sets.append((F[:, 0], gens, R, R_w, sag))
        D = np.stack(sum((_directions(x[0], x[1]) for x in sets), [])
                     + [sum(x[0] for x in sets)], axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            D = D / np.abs(D)
        D = np.where(np.isfinite(D), D, 0.0)
        gaps = [_support_gap(D, Cv, gens, R) for Cv, gens, R, _, _ in sets]
        both = np.min(gaps, axis=0).max(axis=1)
        fail = ~(both > 0)
        if not np.any(fail):
            break
        split_w = np.zeros(cell.size, dtype=bool)
        qrow = np.zeros(cell.size, dtype=bool)
        hq = np.zeros((cell.size, d))
        r = np.arange(cell.size)
        for (Cv, gens, R, R_w, S), gp in zip(sets, gaps):
            jb = np.argmax(gp, axis=1)
            best = gp[r, jb]
            v = D[r, jb]
            harm = np.abs(np.real(np.conj(v)[:, None] * gens))
            bad = fail & ~(best > 0)
            # the same set without the frequency generator and R_w: what
            # perfect frequency resolution at w_c would leave
            no_w = _support_gap(D, Cv, gens[:, 1:], R - R_w).max(axis=1)
            if gain is None:
                split_w |= bad & (no_w > 0)
                qrow |= bad & ~(no_w > 0)
            else:  # a gain path: its arc's sag (gone by splitting the arc) first
                no_s = _support_gap(D, Cv, gens, R - S).max(axis=1)
                no_ws = _support_gap(D, Cv, gens[:, 1:], R - R_w - S).max(axis=1)
                split_w |= bad & (no_w > 0) & ~(no_s > 0)
                qrow |= bad & ~(no_w > 0) & ~(no_s > 0) & ~(no_ws > 0)
            hq = np.maximum(hq, np.where(bad[:, None], harm[:, 1:], 0.0))
        if gain is not None:  # an arc that ends where the frequency sets it
            active, first = gain.w_first(w, rw, g1, g2)
            qrow &= ~active
            split_w = (split_w & ~active) | first
        give_up = qrow | (fail & (count[cell] > _INNER_MAX)) | \
            (fail & (level == _INNER_LEVELS))
        if np.any(give_up):
            cg = cell[give_up]
            ok[cg] = False
            np.maximum.at(score, cg, hq[give_up] + cp["mass"][cg])
        live = fail & ok[cell]
        split_w &= live
        split_g = live & ~split_w
        h = 0.5 * rw[split_w]
        gm = 0.5 * (g1[split_g] + g2[split_g])
        cell = np.concatenate([cell[split_w], cell[split_w], cell[split_g], cell[split_g]])
        w = np.concatenate([w[split_w] - h, w[split_w] + h, w[split_g], w[split_g]])
        rw = np.concatenate([h, h, rw[split_g], rw[split_g]])
        g1, g2 = (np.concatenate([g1[split_w], g1[split_w], g1[split_g], gm]),
                  np.concatenate([g2[split_w], g2[split_w], gm, g2[split_g]]))
        if gain is not None:
            g1, g2, need = gain.clip(w, rw, g1, g2)
            cell, w, rw, g1, g2 = cell[need], w[need], rw[need], g1[need], g2[need]
    score[~ok & (score.sum(axis=1) == 0)] = 1.0
    return ok, score


# --------------------------------------------------------------------------
# point crossings (counterexamples)
# --------------------------------------------------------------------------
_GRIDS = {}


def _grid(M, K):
    """Frequencies ``[0, pi]`` (M + 1) and ``e^{jkw}`` (M + 1, K), cached."""
    if (M, K) not in _GRIDS:
        w = np.linspace(0.0, math.pi, M + 1)
        _GRIDS[M, K] = (w, np.exp(1j * np.outer(w, np.arange(K))))
    return _GRIDS[M, K]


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
    h = np.imag(A * np.conj(B))
    pi_, ii = np.nonzero(np.sign(h[:, :-1]) * np.sign(h[:, 1:]) < 0)
    lo, hi = w[ii], w[ii + 1]
    hlo = h[pi_, ii]
    for _ in range(44):
        mid = 0.5 * (lo + hi)
        Em = np.exp(1j * np.outer(mid, k))
        hm = np.imag((a[pi_] * Em).sum(1) * np.conj((b[pi_] * Em).sum(1)))
        same = (hm > 0) == (hlo > 0)
        lo = np.where(same, mid, lo)
        hlo = np.where(same, hm, hlo)
        hi = np.where(same, hi, mid)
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
        return cls(task, user, design, axes, box)
    except NoFamily:
        raise
    except ValueError as exc:  # no closed form of this model
        raise NoFamily(str(exc)) from exc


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
            f"the pieces are an upper bound of the robust set (the worst operators found "
            f"are real counterexamples), nothing inside is proved for those sub-boxes")
