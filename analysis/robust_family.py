r"""The lifted loop's polynomial family over an operator box, as Chebyshev tensors.

``p(z; g, q) = a(z; q) + g b(z; q)``: the coefficients of ``a`` and ``b``
interpolated exactly on a tensor grid of Chebyshev points per operator axis,
kept on the total-degree simplex, checked against
:func:`symbolic.plants.characteristic_coefficients` at random operators and
gains (section "The family" of :mod:`analysis.robust_bnb`), and re-expanded
on an operator cell by an exact change of variables (:class:`_Family`).
:class:`NoFamily`: the loop has no checked family (the caller falls back).

Rounding (audit14).  Every term of the bounds is proved, for IEEE doubles
rounding to nearest, the products as real inner products in some order and
mpmath's cosines: the interpolation (:meth:`_Family._chebyshev`: the node
values' own bound times the Lebesgue constant, the nodes' rounding by
Markov's and Bernstein's inequalities, the DCT as explicit products by the
rounded matrix, the dropped terms' absolute sums) and the change of
variables onto cells (:meth:`_Family.sub`, an a posteriori residual bound).
"Every operator of the box" means every real operator in the box whose
endpoints are the given floats; the values at the nodes are those of the
closed form at the float operators, its bound covering its own rounding and
its inputs' (:func:`symbolic.plants._structure_from`).
"""

from __future__ import annotations

import functools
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


@functools.lru_cache(maxsize=64)
def _cos_table(n1):
    """``cos(pi r / (2 n1))`` for ``r = 0 .. 4 n1 - 1``, each the double
    nearest the true value (mpmath at 120 bits, rounded to nearest; the
    exact values ``0`` and ``+-1`` exactly): ``|t~_r - t_r| <= u' |t_r|``,
    ``u' = 2^-53 (1 + 2^-26)`` (the 120-bit error, below ``2^-110``, is
    below ``2^-79 |t_r|`` since every non-zero ``|t_r| >= sin(pi / (2 n1))
    >= 1 / n1``), so ``|t~_r - t_r| <= 2u |t~_r|``.  Read-only."""
    import mpmath

    out = np.empty(4 * n1)
    with mpmath.workprec(120):
        for r in range(4 * n1):
            q = r % (2 * n1)
            if q == n1:
                out[r] = 0.0
            elif q == 0:
                out[r] = 1.0 if r == 0 else -1.0
            else:
                out[r] = float(mpmath.cos(mpmath.pi * r / (2 * n1)))
    out.setflags(write=False)
    return out


def _cheb_nodes(n1):
    """The ``n1`` first-kind Chebyshev nodes ``cos((j + 1/2) pi / n1)``
    (descending), each the double nearest its true value (:func:`_cos_table`)."""
    return _cos_table(n1)[1:2 * n1:2].copy()


@functools.lru_cache(maxsize=64)
def _dct_matrix(n1):
    """``D[m, j] = cos(pi m (2 j + 1) / (2 n1)) = T_m(x_j)``, each the double
    nearest its true value (:func:`_cos_table`, the argument reduced exactly
    in integers: ``m (2 j + 1) mod 4 n1``).  Read-only."""
    m, j = np.arange(n1)[:, None], np.arange(n1)[None]
    D = _cos_table(n1)[(m * (2 * j + 1)) % (4 * n1)]
    D.setflags(write=False)
    return D


def _axis_product(D, Y, ax):
    """``sum_j D[m, j] Y[..., j (axis ax), ...]``: every entry a real inner
    product of length ``n1`` in some order (``np.einsum``'s own loops,
    single-threaded: the stacked BLAS products took 0.36 s against 2.5 ms
    for one 11^4 x 48 axis under load 6, OpenBLAS's threads waiting)."""
    sh = Y.shape
    lead = int(np.prod(sh[:ax], dtype=np.int64))
    Z = np.einsum("mj,ajr->amr", D, Y.reshape(lead, sh[ax], -1))
    return Z.reshape(sh[:ax] + (D.shape[0],) + sh[ax + 1:])


def _dct_coefficients(vals, d):
    r"""Chebyshev coefficients over the first ``d`` axes (first-kind nodes)
    and a bound of their rounding: ``(c, err)``, ``err`` (the trailing
    shape) a bound of ``sum_alpha |c~_alpha - c_alpha|`` over the whole
    ``(n1,)^d`` grid, ``c`` the exact coefficients of the interpolant
    through the given (float) values at the exact nodes.

    ``c_alpha = w_alpha (2 / n1)^d sum_j v_j prod_i T_{alpha_i}(x_{j_i})``
    (``w_alpha = 2^-(number of zero indices)``), applied axis by axis as the
    products ``Y_k = D Y_{k-1}`` by the rounded matrix ``D~``
    (:func:`_dct_matrix`, ``|D~ - D| <= 2u |D~|``, ``u = 2^-53``), each entry
    a real inner product of length ``n1`` (:func:`_axis_product`) within
    ``gamma_{n1} |D~| |Y~|``
    (N. J. Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed.,
    2002, eq. (3.5), any order, with or without fused multiply-adds; plus
    ``n1`` times ``2^-1074`` for underflow).  So ``e_k = Y~_k - Y_k`` obeys
    ``|e_k| <= |D~| ((gamma_{n1} + 2u) |Y~_{k-1}| + (1 + 2u) |e_{k-1}|)``,
    ``e_0 = 0``, evaluated with the same products on the bounds and raised
    by :func:`analysis.verified_det._up`; the scaling ``2^d / n1^d`` (a
    power of two and one division) and the halvings add ``u |c~| / (1 - u)
    <= eps |c~|`` per entry.  No FFT: scipy's DCT (pocketfft) has no stated
    error bound (audit13, audit14)."""
    from .verified_det import _gamma, _up

    n1 = vals.shape[0]
    D = _dct_matrix(n1)
    aD = np.abs(D)
    u = 2.0 ** -53
    alpha = _gamma(n1) + 2 * u
    Y = np.asarray(vals, dtype=float)
    E = np.zeros_like(Y)
    for ax in range(d):
        H = alpha * np.abs(Y) + (1 + 2 * u) * E
        Y = _axis_product(D, Y, ax)
        E = _up(_axis_product(aD, H, ax), n1 + 4)
    scale = 2.0 ** d
    c = Y * scale / float(n1 ** d)
    Es = E * scale / float(n1 ** d)
    for ax in range(d):
        sl = [slice(None)] * c.ndim
        sl[ax] = 0
        c[tuple(sl)] *= 0.5
        Es[tuple(sl)] *= 0.5
    red = tuple(range(d))
    err = _up((Es + _EPS * np.abs(c)).sum(axis=red), n1 ** d + 8)
    return c, err


def _lebesgue(n1):
    r"""An upper bound of the Lebesgue constant of polynomial interpolation at
    the ``n1`` first-kind Chebyshev nodes (the zeros of ``T_{n1}``, degree
    ``n1 - 1``): ``Lambda <= (2 / pi) log(n1) + 1`` (T. J. Rivlin, The
    Chebyshev Polynomials, Wiley 1974, ch. 1: ``Lambda_n < (2/pi) log(n + 1)
    + 1`` for the ``n + 1`` zeros of ``T_{n+1}``), evaluated in float64 and
    raised (:func:`analysis.verified_det._up`).  Checked in
    tests/test_chebyshev_bound.py for ``n1 = 1 .. 60`` against the Lebesgue
    function at 30 digits (its maximum at ``x = +-1``, ``(1/n1) sum_k
    cot((2k + 1) pi / (4 n1))``, R. Guenttner, SIAM J. Numer. Anal. 17 (1980)
    512-520; a fine grid finds nothing above it) and published values."""
    from .verified_det import _up

    return _up(2.0 / math.pi * math.log(n1) + 1.0, 8)


def _node_offset(lo, hi, q, n1, N):
    r"""``max_j kappa_j``, an upper bound: ``kappa_j = |u~_j - x_j| min(N^2,
    N / sqrt(1 - xi_j^2))``, ``xi_j = max(|u~_j|, |x_j|)``, so that ``|p(u~_j)
    - p(x_j)| <= kappa_j max|p|`` for every polynomial ``p`` of degree ``N``
    on ``[-1, 1]`` (Markov's inequality ``|p'| <= N^2 max|p|``, Bernstein's
    ``|p'(x)| <= N max|p| / sqrt(1 - x^2)``, on the segment between the two
    points); ``u~_j = (2 q_j - lo - hi) / (hi - lo)`` the exact scaled position
    of the float operator ``q_j`` (inside the float box ``[lo, hi]``),
    ``x_j = cos((j + 1/2) pi / n1)`` the exact node (mpmath at 200 bits: the
    float operands and their sums exact there, a margin for the division,
    the cosine and the square root).  0 for ``lo == hi`` (every scaled point
    the same operator) or ``N == 0``."""
    import mpmath

    if hi == lo or N == 0:
        return 0.0
    best = mpmath.mpf(0)
    with mpmath.workprec(200):
        lo_, hi_ = mpmath.mpf(lo), mpmath.mpf(hi)
        for j, qj in enumerate(np.asarray(q, dtype=float).tolist()):
            uj = (2 * mpmath.mpf(qj) - lo_ - hi_) / (hi_ - lo_)
            xj = mpmath.cos(mpmath.pi * (2 * j + 1) / (2 * n1))
            xi = max(abs(uj), abs(xj))
            if xi > 1:  # pragma: no cover (q is clipped to the box)
                return math.inf
            k = mpmath.mpf(N) ** 2
            if xi < 1:
                k = min(k, N / mpmath.sqrt(1 - xi * xi))
            best = max(best, abs(uj - xj) * k)
        out = best * (1 + mpmath.mpf(2) ** -40) + mpmath.mpf(2) ** -180
    return float(out) * (1.0 + 2.0 ** -50)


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
    (exact for polynomials of degree < n1), for arrays ``a``, ``b`` (C,):
    scipy's DCT of the values at the nodes, its error bounded a posteriori
    (:func:`_sub_error`), never assumed."""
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
        from .verified_det import _up

        bound_a = _up(np.abs(Ca).sum(axis=0) + ea, Ca.shape[0] + 1)
        bound_b = _up(np.abs(Cb).sum(axis=0) + eb, Cb.shape[0] + 1)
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
        r"""Chebyshev coefficients of ``a`` and ``b`` on the box, packed on the
        total-degree simplex (:func:`_simplex`): ``(Ca, Cb, ea, eb)``, ``Ca``
        (S, K) descending powers, ``ea`` (K,) a bound of ``|a_k(q) - sum_alpha
        Ca_alpha,k T_alpha(u)|`` at every real operator ``q`` of the box (its
        float endpoints as given; ``u`` its exact scaled point), and ``eb``
        the same for ``b``.

        Proof (audit14).  Each coefficient ``f = a_k`` is, in exact
        arithmetic, a polynomial of degree at most ``N`` in each scaled
        operator variable (``analysis.robust_bnb``, "The family"; checked at
        random operators, :meth:`_check`).  So ``f`` equals its interpolant
        on the ``(N + 1)^d`` tensor grid of first-kind nodes ``x_j``, and
        with ``v~_j`` the values computed at the float operators ``q~_j``
        (the nodes rounded to nearest, :func:`_cheb_nodes`, mapped by
        :meth:`_phys` and clipped to the box; ``u~_j`` their exact scaled
        points):

        1. ``|v~_j - f(u~_j)| <= e_j``: the closed form's absolute bound
           (:meth:`_node_values`);
        2. ``|f(u~_j) - f(x_j)| <= ||f|| delta``, ``delta = sum_i max_j
           kappa_ij`` (:func:`_node_offset`: the nodes' offsets against the
           exact cosines at 200 bits, times Markov's ``N^2`` or Bernstein's
           ``N / sqrt(1 - x^2)``), one axis at a time, every point in the box;
           ``||f|| = max |f|`` over the box ``<= Lambda (max|v~| + max e) / (1
           - Lambda delta)`` (``f`` is its own interpolant) and ``<= (sum |c~|
           + r + Lambda max e) / (1 - Lambda delta)`` (the smaller is used);
        3. the interpolant ``I[v~]`` through the computed values at the exact
           nodes has ``||I[v~] - f|| <= Lambda max_j |v~_j - f(x_j)|``,
           ``Lambda = lambda^d`` the tensor grid's Lebesgue constant
           (:func:`_lebesgue`);
        4. its coefficients ``c(v~)`` are computed by explicit products with
           the rounded DCT matrix, ``sum_alpha |c~_alpha - c_alpha(v~)| <=
           r`` (:func:`_dct_coefficients`);
        5. the terms of total degree above ``N`` (exactly 0 for ``f``,
           their computed values rounding) are dropped and their absolute
           sum added (``|T_alpha| <= 1``).

        So ``ea = Lambda (max e + delta ||f||) + r + sum_out |c~|``,
        every term evaluated from non-negative quantities and raised
        (:func:`analysis.verified_det._up`).  What the values' bound ``e``
        covers is :meth:`_node_values`' (the closed form's rounding and its
        inputs', :func:`symbolic.plants._structure_from`); the rest is proved
        here for IEEE doubles rounding to nearest (gradual underflow, no
        overflow), the products as real inner products (:func:`_axis_product`)
        and mpmath's cosines at 120-200 bits."""
        from .verified_det import _up

        n1, d, N = self.n1, self.d, self.N
        if n1 ** d > _MAX_NODES:
            raise NoFamily(f"{n1}^{d} interpolation nodes (over {_MAX_NODES})")
        x = _cheb_nodes(n1)
        phys, delta = [], 0.0
        for i in range(d):
            lo, hi = self.box[self.axes[i]]
            q = np.clip(self._phys(i, x), min(lo, hi), max(lo, hi))
            phys.append(q)
            delta += _node_offset(lo, hi, q, n1, N)
        grids = np.meshgrid(*phys, indexing="ij")
        ops = dict(zip(self.axes, grids))
        a, b, ea, eb = self._node_values(ops)
        K = a.shape[-1]
        lam = _up(_lebesgue(n1) ** d, d)
        md = _up(delta, d)                       # sum_i max_j kappa_ij
        markov = _up(lam * md, 1)
        if not markov < 0.5:
            raise NoFamily(f"the nodes' rounding (kappa {delta:.3g}) is too large for "
                           f"degree {N}")
        Ca, ra = _dct_coefficients(a, d)
        Cb, rb = _dct_coefficients(b, d)
        Ca, Cb = Ca.reshape(-1, K), Cb.reshape(-1, K)
        red = tuple(range(d))
        flat = _simplex(n1, d)["flat"]
        out = np.ones(n1 ** d, dtype=bool)
        out[flat] = False

        def bound(v, e, r, C):
            emax = e.max(axis=red)
            # ||f|| (max over the box): f is its own interpolant, and I[v~]'s
            # coefficients are within r of the computed ones
            norm = np.minimum(
                _up(lam * (np.abs(v).max(axis=red) + emax) / (1.0 - markov), 6),
                _up((np.abs(C).sum(axis=0) + r + lam * emax) / (1.0 - markov),
                    C.shape[0] + 8))
            nodes = _up(lam * (emax + md * norm), 4)
            return _up(nodes + r + np.abs(C[out]).sum(axis=0), int(out.sum()) + 4)

        ea_t = bound(a, ea, ra, Ca)
        eb_t = bound(b, eb, rb, Cb)
        return Ca[flat], Cb[flat], ea_t, eb_t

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
        from .verified_det import _up

        a, ea, _ = _coefficients(self.task, self.user, self.design, ops, 0.0)
        c1, e1, _ = _coefficients(self.task, self.user, self.design, ops, 0.5)   # g = 1
        # b = c1 - a: the two bounds plus the subtraction's rounding, u |c1 - a|
        # <= eps |fl(c1 - a)| (audit14: was 2 eps |c1|, short by u |a| where
        # |a| > 3 |c1|)
        b = c1 - a
        return a, b, ea, _up(ea + e1 + _EPS * np.abs(b), 3)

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
        r"""Chebyshev tensors of cells ``[lo, hi]`` (scaled, (C, d)):
        ``(Ca, Cb, ea, eb)`` (packed on the total-degree simplex, (C, S, K):
        an affine change of each variable keeps the total degree), ``ea``
        (C, K) a bound of ``|a_k(u) - sum_beta Ca_beta,k T_beta(t)|`` at every
        ``u = c + r t`` of the cell inside the box (``c, r`` the floats
        ``(lo + hi) / 2``, ``(hi - lo) / 2``: exact for the branch and bound's
        bisected cells), the family's own bound included.

        Proof (audit14).  Along axis ``i`` the computed rows ``P~_n(t) =
        sum_{m <= n} M~[n, m] T_m(t)`` (:func:`_sub_matrices`) stand for
        ``T_n(y(t))``, ``y = c + r t``; their error ``E_n = P~_n - T_n o y``
        obeys ``E_{n+1} = 2 y E_n - E_{n-1} + R_n`` with the residuals ``R_n =
        P~_{n+1} - 2 y P~_n + P~_{n-1}`` (computed from ``M~``, their own
        rounding within ``gamma_6`` of the terms' magnitudes), so pointwise
        ``E_n = U_{n-1}(y) E_1 - U_{n-2}(y) E_0 + sum_k U_{n-1-k}(y) R_k`` and,
        with ``|U_m(y)| <= (m + 1) psi``, ``|T_n(y)| <= psi`` (``psi = 1`` for
        ``|c| + |r| <= 1``, else ``1 + 2 N^2 (|c| + |r| - 1)``),
        ``||E_n|| <= eps_i = psi (N ||E_1|| + (N - 1) ||E_0|| + sum_k (N - k)
        ||R_k||)`` (sup norms on ``[-1, 1]`` bounded by absolute coefficient
        sums).  The polynomial ``h = sum_alpha C~_alpha prod_i P~_{alpha_i}``
        then lies within ``sum |C~| (prod_i (psi_i + eps_i) - prod_i psi_i)
        <= sum |C~| Psi sigma (1 + 2 sigma)`` (``sigma = sum_i eps_i``) of the
        box's polynomial, and the computed tensors (sums of at most ``n1``
        products per entry, axis by axis) within ``sum |C~| R`` of ``h``'s
        coefficients, ``R = rho_i (gamma_{n1+1} prod_{l<i} (1 + gamma)
        rho_l + R_{i-1})``, ``rho_i = max_n sum_m |M~[n, m]|`` (the axis map's
        absolute row sums).  Every bound is evaluated from non-negative terms
        and raised (:func:`analysis.verified_det._up`).  (Before audit14:
        ``4 n1 d eps prod_i (1 + rho_i) sum |C~|``, not proved.)"""
        from .verified_det import _gamma, _up

        C = lo.shape[0]
        n1, N = self.n1, self.N
        sx = _simplex(n1, self.d)
        Ta = np.broadcast_to(self.Ca, (C,) + self.Ca.shape)
        Tb = np.broadcast_to(self.Cb, (C,) + self.Cb.shape)
        g = _gamma(n1 + 1)
        psi_all = np.ones(C)
        sigma = np.zeros(C)
        Rr = np.zeros(C)
        norm = np.ones(C)
        for i in range(self.d):
            ctr, rad = 0.5 * (lo[:, i] + hi[:, i]), 0.5 * (hi[:, i] - lo[:, i])
            Ms = np.tril(_sub_matrices(ctr, rad, n1))       # (C, n, m), m <= n used
            src, nn, mm, starts = sx["sub"][i]
            W = Ms[:, nn, mm][:, :, None]                    # (C, pairs, 1)
            Ta = np.add.reduceat(W * Ta[:, src], starts, axis=1)
            Tb = np.add.reduceat(W * Tb[:, src], starts, axis=1)
            rho = _up(np.abs(Ms).sum(axis=2).max(axis=1), n1 + 1)
            Rr = _up(rho * (g * norm + Rr), 4)
            norm = _up((1.0 + g) * rho * norm, 3)
            psi, eps_i = _sub_error(Ms, ctr, rad, N)
            psi_all = _up(psi_all * psi, 1)
            sigma = _up(sigma + eps_i, 1)
        with np.errstate(over="ignore", invalid="ignore"):
            grow = _up(psi_all * sigma * (1.0 + 2.0 * sigma) + Rr, 4)
            grow = np.where(sigma <= 0.5, grow, np.inf)[:, None]
        ea = _up(self.ea[None] + grow * self._l1()[0][None], 3)
        eb = _up(self.eb[None] + grow * self._l1()[1][None], 3)
        # the tail's bound rides on the first rounding term (only their sum is used)
        ea[:, 0] += self.tail_a
        eb[:, 0] += self.tail_b
        return Ta, Tb, _up(ea, 1), _up(eb, 1)

    def _l1(self):
        """``sum_alpha |Ca_alpha|``, ``sum_alpha |Cb_alpha|`` (K,) (raised; cached)."""
        from .verified_det import _up

        src = getattr(self, "_l1_src", (None, None))
        if src[0] is not self.Ca or src[1] is not self.Cb:
            self._l1_val = (_up(np.abs(self.Ca).sum(axis=0), self.Ca.shape[0]),
                            _up(np.abs(self.Cb).sum(axis=0), self.Cb.shape[0]))
            self._l1_src = (self.Ca, self.Cb)
        return self._l1_val


def _sub_error(P, c, r, N):
    r"""``(psi, eps)`` (C,) for :meth:`_Family.sub`: ``P`` (C, n1, n1) the
    computed change-of-variables rows (``m <= n``), ``c, r`` (C,) the cells'
    centres and radii; ``eps`` bounds ``max_{n <= N} ||P~_n - T_n(c + r t)||``
    on ``t in [-1, 1]`` (the residual recursion in :meth:`_Family.sub`)."""
    from .verified_det import _gamma, _up

    n1 = P.shape[1]
    c = np.asarray(c, dtype=float)
    r = np.asarray(r, dtype=float)
    s = _up(np.abs(c) + np.abs(r), 1)
    over = np.maximum(s - 1.0, 0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        psi = np.where(over == 0.0, 1.0, _up(1.0 + 2.0 * N * N * over, 3))
        psi = np.where(2.0 * N * N * over <= 1.0, psi, np.inf)
    E0 = _up(np.abs(P[:, 0, 0] - 1.0), 1)
    if N == 0:
        return psi, _up(psi * E0, 1)
    E1 = _up(np.abs(P[:, 1, 0] - c) + np.abs(P[:, 1, 1] - r), 3)
    tot = N * E1 + (N - 1) * E0
    if N >= 2:
        pk, pp, pm = P[:, 1:N], P[:, 2:N + 1], P[:, 0:N - 1]     # (C, N - 1, n1)

        def shift(p):  # S(p): 2 t p = r^-1 (2 r t p); t T_m = (T_{m+1} + T_|m-1|) / 2
            out = np.zeros_like(p)
            out[..., 0] = p[..., 1] if n1 > 1 else 0.0
            if n1 > 1:
                out[..., 1] = 2.0 * p[..., 0] + (p[..., 2] if n1 > 2 else 0.0)
            if n1 > 2:
                out[..., 2:n1 - 1] = p[..., 1:n1 - 2] + p[..., 3:n1]
                out[..., n1 - 1] = p[..., n1 - 2]
            return out

        cc, rr = c[:, None, None], r[:, None, None]
        R = pp - 2.0 * cc * pk - rr * shift(pk) + pm
        mag = np.abs(pp) + 2.0 * np.abs(cc) * np.abs(pk) + np.abs(rr) * shift(np.abs(pk)) \
            + np.abs(pm)
        Rn = _up(np.abs(R).sum(axis=2) + _gamma(6) * mag.sum(axis=2), n1 + 8)   # (C, N - 1)
        w = (N - np.arange(1, N)).astype(float)
        tot = tot + Rn @ w
    eps = _up(psi * np.maximum(E0, _up(tot, N + 2)), 2)
    return psi, eps
