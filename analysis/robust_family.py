r"""The lifted loop's polynomial family over an operator box, as Chebyshev tensors.

``p(z; g, q) = a(z; q) + g b(z; q)``: the coefficients of ``a`` and ``b``
interpolated exactly on a tensor grid of Chebyshev points per operator axis,
kept on the total-degree simplex, checked against
:func:`symbolic.plants.characteristic_coefficients` at random operators and
gains (section "The family" of :mod:`analysis.robust_bnb`), and re-expanded
on an operator cell by an exact change of variables (:class:`_Family`).
:class:`NoFamily`: the loop has no checked family (the caller falls back).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = []


#: Largest tensor grid (points) of the interpolation.
_MAX_NODES = 40000


#: Unit roundoff.
_EPS = np.finfo(float).eps


#: Coefficients (descending) whose absolute sums over the box from here on
#: stay below this are bounded as one remainder, not carried in the cells.
_TAIL = 1e-13


class NoFamily(ValueError):
    """The loop has no checked polynomial family (the caller falls back)."""


def _coefficients(task, user, design, ops, k_d):
    """Lifted coefficients (descending) and absolute rounding bounds at
    operator arrays ``ops`` (dict of equal-shape arrays) and scalar ``k_d``.

    Uses the closed forms of :func:`symbolic.plants._structure_from` (the
    tick-rate one, :func:`symbolic.plants._lifted_coefficients` for ``N >
    1``) with array-valued arm terms (the public function takes scalar
    arms) and their absolute bound (``bound="abs"``: the sums' rounding and
    the inputs' own, the rotation factors' included; audit6: the former
    tick-rate bound left out the arm's terms and the inputs, the lifted
    one bounded a sum cancelled to 0 by 64 eps times the largest value of
    that power over the nodes)."""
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
    # the closed form with its absolute rounding bound, the inputs' own
    # (the gains', the rotation factors') included: symbolic.plants._structure_from
    arm = None
    if arm_on:
        arm = (r2 * (M / T**2 + B / T + K), -r2 * (2.0 * M / T**2 + B / T), r2 * M / T**2)
    coef, err = P._structure_from(task, user, p, shp, st, T, arm, bound="abs")
    return coef, np.broadcast_to(err, coef.shape), st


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
