r"""Operator boxes with the controller's own dynamics: the polynomial family.

With a force filter, a virtual mass or a velocity loop
(:mod:`symbolic.controller`) the characteristic polynomial has no closed
form of the kind :func:`symbolic.plants._lifted_coefficients` gives, so the
branch and bound of :mod:`analysis.robust_bnb` needs its coefficients
another way.  This module builds them from the tick model itself, exactly
in the operator, and checks every structural fact the certificate uses.

Structure (checked on the model at run time, never assumed)
-----------------------------------------------------------
The tick matrix ``M(q)`` (:func:`symbolic.controller.tick_dynamic`) takes the
operator ``q`` (arm mass, damping, stiffness, human gain) only through the
operator's force ``f_h``, which enters one chain of rows: ``M(q) = M_0 + u
f(q)'`` with ``f`` affine in ``q`` (checked: the differences of ``M`` along
each axis are rank one with one common column ``u``, and the centre is the
affine combination of the corner and the axis ends, relative 1e-9).  The
fixture's input vectors ``b_i`` (tick ``i`` of a sensor frame) do not depend
on ``q`` and are proportional to ``g = k_d / (1 - k_d)``, and ``M`` does not
depend on ``k_d`` (checked at ``k_d`` = 0, 0.3, 0.5).  So, by the matrix
determinant lemma, ``chi(s; q) = det(sI - M(q))`` and ``n(s; q) = c'
adj(sI - M(q)) beta(s)`` are affine in ``q`` for every ``s``.

The lifted loop (``N`` ticks a frame, ``z = s^N``, ``Phi = M^N``, ``Gamma =
sum_i M^{N-1-i} b_i``, ``c`` the row the held sample reads, ``sigma =
(-1)^{(N-1) n_t}``, ``s_k = s omega^k``) has

.. math::

    \det(zI - \Phi) = \sigma \prod_{k=0}^{N-1} \chi(s_k), \qquad
    c'\,\mathrm{adj}(zI - \Phi)\,\Gamma = \frac{\sigma}{N z} \sum_k
        \Bigl[\prod_{l \ne k} \chi(s_l)\Bigr] n(s_k),
    \quad \beta(s) = \sum_i s^{N-i} b_i

(``(zI - M^N)^{-1} = (N z)^{-1} sum_k s_k (s_k I - M)^{-1}``; the polynomial
parts of ``(sI - M)^{-1} M^j`` cancel in the sum over the roots of unity),
and the characteristic polynomial is ``p(z) = z^{L'} det(zI - Phi) - s_e c'
adj(zI - Phi) Gamma`` (``L'`` the frame register, ``s_e`` the error scale):
affine in ``g`` and of total degree at most ``N`` in ``q``.  Its values at
``n + 1`` points of a rotated circle give the coefficients (an inverse DFT).
In the operator the two products are multiplied out factor by factor in
the Chebyshev basis of the scaled box (``chi(s_k; u)`` and ``n(s_k; u)``
are affine in ``u``; ``prod_k (chi_k + eps n_k)`` to first order in
``eps`` gives both), so the ``C(N + d, d)`` coefficients of total degree
``<= N`` come out exactly in ``q``, with no interpolation grid
(:meth:`_TickFamily._chebyshev`; the grid route of
:class:`analysis.robust_bnb._Family` is the test's independent reference).

Rounding (audit13: bounded; before, estimated from two evaluations)
------------------------------------------------------------------
What is evaluated in floating point: at the ``P = N K`` points ``s_{jk}``
(``K = n + 1``, ``s^N = z_j = e^{i phi} w^j``) the values ``chi_j(s) =
det(s I - M_j)`` and ``n_j(s) = c' adj(s I - M_j) beta(s)`` of the ``d + 1``
tick matrices (the box's corner and axis ends), then their products in the
Chebyshev basis and the inverse DFT.  Theorem: the coefficients' allowances
``(ea, eb)`` of :meth:`_TickFamily._chebyshev` bound ``sum_alpha |c~_alpha
- c_alpha|`` per power, ``c_alpha`` the exact Chebyshev coefficients of the
lifted family of the tick matrices *as computed*: ``M_0`` (float64, from
:func:`symbolic.controller.tick_dynamic`) and ``M_0 + u f_j'`` with the float
rank-one factors read off the computed axis ends (which they reproduce to
``8 eps`` of the largest entry, checked; where they do not, each computed
``M_j`` itself), so exactly affine and rank one in the operator as the
model's (module docstring), with the corner's input vectors ``b_i`` for
every operator (the model's do not depend on it; the computed ones are
checked equal to relative 1e-9).  The matrices' own construction from the
model's parameters is NOT covered (:data:`_ETA`; ``StableSet.rounding =
"computed"`` says so), nor is the rotation factors' rounding (refused above
a relative :data:`_KAPPA_REL_MAX`).  Proof, step by step
(:meth:`_TickFamily._circle_bounded`, :meth:`_TickFamily._product_bounded`):

1. Points: ``theta = phi / N + 2 pi m / (K N)`` and ``e^{i theta}`` in
   floating point lie within ``delta_s = 64 u (2 pi + |phi| / N)`` of the
   exact point (a few roundings of values below ``2 pi + 1``, ``math.pi``
   within ``u pi``, libm's sine and cosine within a few ulps; assumed
   accurate to 8 ulps).  ``X~ = fl(s~ I - M~_j)`` is within ``G = delta_s I +
   u |diag X~|`` of ``s I - M~_j`` (only the diagonal is rounded).
   ``beta(s) = sum_i s^{N-i} b_i`` by repeated products, each power's error
   bounded recursively (``|p s~ - s^k| <= |p| delta_s + |p - s^{k-1}| +
   3 u |p|``), the sum's by ``N u``.
2. ``det Y`` and the bilinear forms ``w' Y^{-1} v`` (``w`` in ``c, f_1..f_d``,
   ``v`` in ``u, beta``) for ``Y = s I - M~_0`` by
   :func:`analysis.verified_det.enclose` (its theorem: LU preconditioners,
   ``det`` of the preconditioned matrix by its trace and Frobenius norm,
   bilinear forms by ``B^{-1} = I - F B^{-1}``), after an exact similarity
   by powers of 2 (scipy's balancing; the arm's entries reach 5e4 beside
   unit diagonals); then ``chi_j = det Y (1 - f_j' Y^{-1} u)`` (determinant
   lemma) and ``n_j = det Y ((1 - f_j' Y^{-1} u) c' Y^{-1} beta + (c' Y^{-1}
   u)(f_j' Y^{-1} beta))`` (Sherman-Morrison, multiplied out) in ball
   arithmetic: one enclosure a point.  (The residual ``M~_j - M~_0 - u
   f_j'``, ~``u |M~_j - M~_0|`` with entries up to 5e4, is not carried as a
   perturbation: it moved ``chi`` by 4e-13 relative, which the 4-state
   pure-mass loop cannot afford; it is rounding of the construction, which
   is not covered anyway.)
3. Products of ``N`` affine Chebyshev forms: the structure constants of the
   Chebyshev product (``u T_0 = T_1``, ``u T_n = (T_{n+1} + T_{n-1}) / 2``)
   are non-negative, so factors within balls ``|e - e~| <= r`` give an
   exact product within ``P(|e~| + r) - P(|e~|)`` (``P`` of the majorant
   forms, exact arithmetic) of the exact product of the computed factors,
   and each step's rounding is at most ``gamma_{d+5}`` (``gamma_{2d+7}`` for
   the first-order part ``Q``) times the majorant: ``gamma_{N(d+5)}`` after
   ``N`` steps (induction; ``(1 + gamma_a)^b - 1 <= gamma_{ab}``).  The
   majorants are computed in floating point from non-negative terms, so
   divided by ``1 -+ gamma_{N(d+6)}`` (``gamma_{N(2d+8)}`` for ``Q``).
4. The inverse DFT as a matrix of powers ``z_j^e = e^{i (e phi + 2 pi (e j
   mod K) / K)}`` (each within ``64 u (2 pi + |e phi|)``; the factors
   ``z^{L'}`` and ``1 / z`` folded into ``e``), by
   :func:`analysis.verified_det._cmm` with its inner-product bound; the
   real part of a complex enclosure of a real coefficient keeps the bound.

Each coefficient's allowance is summed over the Chebyshev terms
(``|T_alpha| <= 1``).  The grid route (:meth:`_TickFamily._node_values`:
the tests' independent reference and the tail of :meth:`at_full`, never a
proof) keeps the two-rotation estimate.  The family is then checked against
``characteristic_coefficients(method="det")`` (LU of the whole lifted
matrix, an independent route) at random operators and two gains.  A failed
check raises :class:`analysis.robust_bnb.NoFamily` with the reason: the
caller then reports sampled operators, NOT certified.

Measured (audit13, largest allowance against the two-rotation estimate's):
the 4-state pure-mass loop with a 10 Hz filter 1.4x (a; b 2.7x), the
paper's lifted path with a 5 Hz filter over the literature's arms 124x
(4.9e-10; b 244x), 0.5 kg of virtual mass 89x, the 50.37 Hz filter at 2 N
with the human's gain and 0.25 s of delay (78 states) 349x (1.3e-8), the
cone with virtual mass 53x.  The family's build 3.6-4.2x the CPU time of
the two rotations (0.135 -> 0.484 s on the 5 Hz path, load 6).
"""

from __future__ import annotations

import math

import numpy as np

from .robust_bnb import _EPS, NoFamily, _Family, _simplex, _times_u

__all__ = []

#: Relative tolerance of the structure checks on the tick matrices.
_RTOL = 1e-9

#: Safety factor on the measured rounding discrepancy.
_SAFETY = 16.0


#: Largest relative rounding of the cone's rotation factors the tick family
#: takes on: its allowance bounds the evaluation of the tick matrices as
#: computed, which carry the factors as computed, so their own rounding
#: (absolute ~eps A |x| for a turn x per tick, unbounded relative to kappa
#: where the cosine is near zero; symbolic.plant_inputs._rotation_error) is
#: not in it: above this the family is refused (audit6).
_KAPPA_REL_MAX = 1e-13


#: Entrywise relative allowance for the tick matrices' and input vectors'
#: own float64 construction that the bounded route covers: none (the
#: matrices as computed).  Tried (audit13): 1e-11
#: (:data:`analysis.matrix_verdict.MATRIX_ETA`) left the paper's path with a
#: 5 Hz filter over the literature's arms NOT certified (2016 operator cells
#: undecided), 2^-46 the pure-mass tick loop with a 10 Hz filter
#: (tests/test_robust_ctrl.py): the arm's rows ``-a, 2a, -a`` (``a = M /
#: T^2`` up to 5e4) cancel exactly in floating point too, which an entrywise
#: relative allowance does not see.
_ETA = 0.0


def _tick(task, user, design, op, k_d):
    """Tick matrices of one operator: ``(M, bvec, c, st, extra)``.

    ``M`` (nt, nt), ``bvec`` (N, nt) the input vectors per frame tick, ``c``
    the held sample's row (nt,) and the structure; the assembly of
    :func:`symbolic.plants.plant_arrays` before the lifting."""
    from symbolic import plants as P
    from symbolic.controller import controller_dynamics, tick_dynamic

    d = {**design, **op}
    task = P._as_task(task)
    T = float(d["servo_period"])
    M_, B_, K_ = (float(d.get(k, 0.0)) for k in ("arm_mass", "arm_damping", "arm_stiffness"))
    arm_on = bool(M_ or B_ or K_)
    p, shp, st, T, _ = P._validate(
        task, user, d["c"], d["c_tau"], k_d, d["force"], d.get("human_gain", 0.0),
        d.get("error_scale", 1.0), T, d.get("servo_delay", 0.0), d.get("sensor_period"),
        d.get("sensor_latency", 0.0), d.get("human_delay", 0.0), arm=arm_on)
    be, bm, bh = P._coefficients(task, user, p, shp)
    km, kh = P._rotation(task, user, p, shp, st, T)
    Kh = np.broadcast_to(p["human_gain"], shp)
    cd = controller_dynamics(d.get("force_filter_hz"), d.get("virtual_mass", 0.0),
                             d.get("velocity_bandwidth_hz"), task=P._family(task))
    alpha = None
    if task == "rcm" and cd.active:
        alpha = np.broadcast_to(p["c"] * p["force"] * T, shp)
    arm = None
    if arm_on:
        r2 = float(d.get("lever_arm", 0.1)) ** 2 if P._family(task) == "rcm" else 1.0
        arm = (r2 * (M_ / T**2 + B_ / T + K_), -r2 * (2.0 * M_ / T**2 + B_ / T),
               r2 * M_ / T**2)
    M, bvec, extra = tick_dynamic(st, T, be, bm, bh, Kh, user == "human", km, kh, arm, cd,
                                  np.broadcast_to(p["c"], shp),
                                  np.broadcast_to(p["c_tau"], shp), alpha)
    nt = M.shape[-1]
    c = np.zeros(nt)
    c[st.sensor_index if st.merged else 0] = 1.0
    return M, bvec, c, st, float(p["error_scale"]), extra


def _rank_one_factors(D):
    """``(u, [f_j])`` with ``D_j = u f_j'`` for the operator's axis differences
    ``D_j`` of the tick matrix, read off the matrices themselves (``f_j`` the
    row of the largest entries, ``u`` that column over its entry), or None
    when the reconstruction misses any entry by more than ``8 eps`` of the
    largest (the LU per operator is used then).  Within that, the factored
    matrices equal the model's to its own rounding."""
    stack = np.hstack(D)
    big = np.abs(stack).max()
    if not big > 0.0:
        return None
    r, c = np.unravel_index(int(np.argmax(np.abs(stack))), stack.shape)
    u = stack[:, c] / stack[r, c]
    fs = [Dj[r].copy() for Dj in D]
    for Dj, f in zip(D, fs):
        if np.abs(Dj - np.outer(u, f)).max() > 8 * _EPS * big:
            return None
    return u, fs


class _TickFamily(_Family):
    """The family of :class:`analysis.robust_bnb._Family` from the tick model
    (module docstring): any loop whose tick matrix is affine and rank one in
    the operator, the controller elements included."""

    source = ("the tick model's determinants (rank one in the operator, lifted through "
              "the roots of unity; evaluation rounding bounded by verified determinants for "
              "the tick matrices as computed)")
    _ref_name = "characteristic_coefficients(method='det')"

    def _structure(self):
        from symbolic.controller import controller_dynamics

        if self.user != "human":
            raise NoFamily("no operator")
        ax, box = self.axes, self.box
        d = len(ax)
        lo = {a: box[a][0] for a in ax}
        ops = [lo] + [dict(lo, **{a: box[a][1]}) for a in ax]
        ops.append({a: 0.5 * (box[a][0] + box[a][1]) for a in ax})
        from symbolic.plant_inputs import _rotation_rel

        # a fixture's quadrature factors by an estimate (audit9: the check
        # took the built-in cone only)
        rel = _rotation_rel(self.task, self.user, dict(self.design, **lo), fixtures=True)
        if not rel <= _KAPPA_REL_MAX:
            who = "the cone's" if self.task == "rcm" else "the fixture's (estimated)"
            raise NoFamily(f"{who} rotation factors are rounded to a relative {rel:.2g} "
                           f"> {_KAPPA_REL_MAX:g} (a large turn per tick), which the tick "
                           f"family's allowance (the evaluation of the tick matrices as "
                           f"computed) does not cover")
        g1 = [self._tick_op(op, 0.5) for op in ops]
        M0, b0, c, st, s_e, extra = g1[0]
        # M independent of k_d, b_i proportional to g (g = 1 at k_d = 0.5)
        for kd in (0.0, 0.3):
            Mk, bk = self._tick_op(ops[0], kd)[:2]
            g = kd / (1.0 - kd)
            scale = np.abs(M0).max() + 1e-300
            if np.abs(Mk - M0).max() > _RTOL * scale:
                raise NoFamily("the tick matrix depends on k_d (not affine in g)")
            if np.abs(bk - g * b0).max() > _RTOL * (np.abs(b0).max() + 1e-300):
                raise NoFamily("the fixture's input is not proportional to g")
        # M affine and rank one in the operator, one common column; b free of it
        D = [g1[1 + j][0] - M0 for j in range(d)]
        scale = max(np.abs(M0).max(), max((np.abs(x).max() for x in D), default=0.0)) + 1e-300
        for j in range(d):
            if np.abs(g1[1 + j][1] - b0).max() > _RTOL * (np.abs(b0).max() + 1e-300):
                raise NoFamily(f"the fixture's input depends on {ax[j]}")
        centre = M0 + 0.5 * sum(D, np.zeros_like(M0))
        if np.abs(g1[-1][0] - centre).max() > _RTOL * scale:
            raise NoFamily("the tick matrix is not affine in the operator")
        if d:
            stack = np.hstack(D)
            sv = np.linalg.svd(stack, compute_uv=False)
            if sv.size > 1 and sv[1] > _RTOL * max(sv[0], 1e-300):
                raise NoFamily("the operator enters the tick matrix with rank > 1")
        self._refs = [x[:2] for x in g1[:1 + d]]
        self._rank1 = _rank_one_factors(D) if d else None
        self._c, self._s_e, self._st_tick = c, s_e, st
        if not controller_dynamics(self.design.get("force_filter_hz"),
                                   self.design.get("virtual_mass", 0.0),
                                   self.design.get("velocity_bandwidth_hz"),
                                   task=self.task).active:
            self.source = ("the tick model's determinants (no controller element; the closed "
                           "form exists too)")
        self._tables = {}
        return st

    def _tick_op(self, op, kd):
        return _tick(self.task, self.user, self.design, op, kd)

    def _sizes(self):
        """``(N, nt, n)``: sensor ticks a frame, the tick model's states and
        the lifted loop's (``nt`` plus the frame's delay line)."""
        st = self._st_tick
        nt = self._refs[0][0].shape[-1]
        return st.sensor_ticks, nt, nt + st.frame_line

    def _circle_data(self, phi):
        """Tick-level data at the rotated points ``s_{jk}``: ``chi`` and
        ``n`` (affine in the operator: values at the corner and the axis
        ends), for the ``K = n + 1`` frame points ``z_j = e^{i phi} w^j``."""
        if phi in self._tables:
            return self._tables[phi]
        N, nt, n = self._sizes()
        M0, b0 = self._refs[0]
        K = n + 1
        j = np.arange(K)
        k = np.arange(N)
        # s_{jk} = e^{i (phi + 2 pi j / K) / N} omega^k, omega = e^{2 pi i / N}
        s = np.exp(1j * ((phi + 2 * math.pi * j / K)[:, None] / N + 2 * math.pi * k[None] / N))
        sf = s.reshape(-1)
        beta = np.einsum("pi,it->pt", sf[:, None] ** (N - np.arange(N))[None], b0)  # (P, nt)
        eye = np.eye(nt)
        chis, ns = [], []
        if self._rank1 is not None:   # one LU per point: the matrix determinant lemma
            u, fs = self._rank1
            X = sf[:, None, None] * eye - M0[None]
            chi0 = np.linalg.det(X)
            Y = np.linalg.solve(X, np.stack([np.broadcast_to(u, (sf.size, nt)), beta], -1))
            yu, yb = Y[..., 0], Y[..., 1]
            cu, cb = yu @ self._c, yb @ self._c
            for f in [np.zeros(nt)] + fs:
                fu, fb = yu @ f, yb @ f
                chis.append((chi0 * (1.0 - fu)).reshape(K, N))
                ns.append((chi0 * ((1.0 - fu) * cb + cu * fb)).reshape(K, N))
            out = (s, np.array(chis), np.array(ns), np.exp(1j * phi), K, n)
            self._tables[phi] = out
            return out
        for M, _ in self._refs:
            X = sf[:, None, None] * eye - M[None]
            chi = np.linalg.det(X)
            y = np.linalg.solve(np.swapaxes(X, 1, 2),
                                np.broadcast_to(self._c, (sf.size, nt))[..., None])[..., 0]
            nv = chi * np.einsum("pt,pt->p", y, beta)
            chis.append(chi.reshape(K, N))
            ns.append(nv.reshape(K, N))
        out = (s, np.array(chis), np.array(ns), np.exp(1j * phi), K, n)
        self._tables[phi] = out
        return out

    def _values_at(self, ops, phi):
        """``a`` and ``b`` ascending-power values' coefficients at ``ops``."""
        s, chis, ns, rot, K, n = self._circle_data(phi)
        st = self._st_tick
        N, nt = st.sensor_ticks, self._refs[0][0].shape[-1]
        shape = np.broadcast_shapes(*(np.shape(v) for v in ops.values())) if ops else ()
        t = [np.broadcast_to((np.asarray(ops[a], dtype=float) - self.box[a][0])
                             / (self.box[a][1] - self.box[a][0]), shape)
             for a in self.axes]
        chi = np.broadcast_to(chis[0], shape + chis.shape[1:]).astype(complex)
        nv = np.broadcast_to(ns[0], shape + ns.shape[1:]).astype(complex)
        for i, ti in enumerate(t):
            chi = chi + ti[..., None, None] * (chis[1 + i] - chis[0])
            nv = nv + ti[..., None, None] * (ns[1 + i] - ns[0])
        sigma = -1.0 if ((N - 1) * nt) % 2 else 1.0
        z = rot * np.exp(2j * math.pi * np.arange(K) / K)           # (K,)
        # prod over k and prod over l != k (prefix and suffix products)
        pre = np.cumprod(np.concatenate([np.ones(shape + (K, 1)), chi[..., :-1]], -1), -1)
        suf = np.cumprod(np.concatenate([np.ones(shape + (K, 1)), chi[..., :0:-1]], -1),
                         -1)[..., ::-1]
        Dz = sigma * pre[..., -1] * chi[..., -1]
        W = sigma / (N * z) * (pre * suf * nv).sum(-1)
        Lp = st.frame_line
        av = z ** Lp * Dz
        bv = -self._s_e * W
        mag = (np.abs(av) + np.abs(self._s_e) / N * (np.abs(pre * suf * nv)).sum(-1)
               + np.abs(chi).prod(-1))
        # ascending coefficients: c_m = e^{-i phi m} (DFT of the values) / K
        ph = np.exp(-1j * np.angle(rot) * np.arange(K))
        ca = np.fft.fft(av, axis=-1) / K * ph
        cb = np.fft.fft(bv, axis=-1) / K * ph
        return ca, cb, mag.max(-1)

    def _chebyshev(self):
        """:meth:`analysis.robust_bnb._Family._chebyshev` from the products of
        :meth:`_product_bounded` (no interpolation: no Lebesgue constant, no
        grid): every rounding of the evaluation bounded for the tick matrices
        as computed (module docstring, "Rounding"), each coefficient's bound
        summed over the terms (``|T_alpha| <= 1``)."""
        phi = 0.5 * math.pi / (1.0 + self._st_tick.n_states) * 0.5
        a, b, ea, eb = self._product_bounded(phi)
        Ca, Cb = a.real[:, ::-1].copy(), b.real[:, ::-1].copy()   # descending
        Ca[:, 0] = 0.0
        Ca[0, 0] = 1.0   # monic (exact): the leading coefficient is free of the operator
        return Ca, Cb, ea[::-1].copy(), eb[::-1].copy()

    def _circle_bounded(self, phi):
        """``chi_j(s)`` and ``n_j(s)`` at the points ``s_{jk}`` of the rotation
        ``phi`` with rigorous radii (module docstring, "Rounding", steps 1-2):
        ``(chis, r_chis, ns, r_ns)``, each (d + 1, K, N)."""
        from .verified_det import _U, _up, badd, bmul, enclose

        N, nt, n = self._sizes()
        M0, b0 = self._refs[0]
        K = n + 1
        d = len(self._refs) - 1
        # s = e^{i theta}, theta = phi / N + 2 pi m / (K N), m = j + k K < K N
        m = (np.arange(K)[:, None] + K * np.arange(N)[None]).reshape(-1)
        theta = phi / N + 2.0 * math.pi * m / (K * N)
        sf = np.exp(1j * theta)
        delta_s = 64.0 * _U * (2.0 * math.pi + abs(phi) / N)
        from scipy.linalg import matrix_balance

        eye = np.eye(nt)
        ab0 = np.abs(b0)
        # beta(s) = sum_i s^{N-i} b_i by repeated products, its error bounded
        pw, epw = np.ones_like(sf), np.zeros(sf.size)
        beta = np.zeros((sf.size, nt), dtype=complex)
        rbeta = np.zeros((sf.size, nt))
        for i in range(N - 1, -1, -1):
            epw = _up(np.abs(pw) * delta_s + epw + 3.0 * _U * np.abs(pw), 6)
            pw = pw * sf                                        # s^{N-i}
            beta += pw[:, None] * b0[i][None]
            rbeta += (epw[:, None] + _ETA * np.abs(pw)[:, None]) * ab0[i][None]
            rbeta += 3.0 * _U * (np.abs(pw)[:, None] * ab0[i][None])
        rbeta = _up(rbeta + N * _U * np.abs(beta), 4 * N + 4)
        shape = (d + 1, K, N)

        def similar(Mj, X, G, W, V, rV):
            # an exact similarity by powers of 2 (balancing): det(D^-1 Y D) =
            # det Y, w' Y^-1 v = (w' D)(D^-1 Y D)^-1 (D^-1 v)
            _, (dsc, _) = matrix_balance(Mj, permute=False, separate=True)
            dsc = np.exp2(np.round(np.log2(dsc)))
            return (X / dsc[:, None] * dsc[None], G / dsc[:, None] * dsc[None],
                    W * dsc, V / dsc[:, None], rV / dsc[:, None])

        def points(Mj):
            X = sf[:, None, None] * eye - Mj[None]
            G = _ETA * np.abs(Mj)[None] + (delta_s + _U * np.abs(
                np.diagonal(X, axis1=1, axis2=2)))[:, :, None] * eye
            return X, _up(G, 3)

        if self._rank1 is not None or d == 0:
            # the rank-one family M_j = M_0 + u f_j' of the float factors (one
            # enclosure a point): chi_j = det Y (1 - f_j' Y^-1 u), n_j = det Y
            # ((1 - f_j' Y^-1 u) c' Y^-1 beta + (c' Y^-1 u)(f_j' Y^-1 beta))
            uvec, fs = self._rank1 if d else (np.zeros(nt), [])
            X, G = points(M0)
            W = np.broadcast_to(np.stack([self._c] + list(fs)).astype(complex),
                                (sf.size, d + 1, nt))
            V = np.stack([np.broadcast_to(uvec, (sf.size, nt)).astype(complex), beta], -1)
            rV = np.stack([np.zeros((sf.size, nt)), rbeta], -1)
            scale = np.abs(M0) + sum(np.abs(np.outer(uvec, f)) for f in fs)
            det, rdet, Z, rZ, _ = enclose(*similar(scale, X, G, W, V, rV))
            cu, rcu, cb, rcb = Z[:, 0, 0], rZ[:, 0, 0], Z[:, 0, 1], rZ[:, 0, 1]
            chis, rchis, ns, rns = [], [], [], []
            for j in range(d + 1):
                if j == 0:
                    om, rom = np.ones_like(det), np.zeros(det.shape)
                    fb, rfb = np.zeros_like(det), np.zeros(det.shape)
                else:
                    om, rom = badd(1.0, 0.0, Z[:, j, 0], rZ[:, j, 0], -1.0)
                    fb, rfb = Z[:, j, 1], rZ[:, j, 1]
                ch, rch = bmul(det, rdet, om, rom)
                t1, rt1 = bmul(om, rom, cb, rcb)
                t2, rt2 = bmul(cu, rcu, fb, rfb)
                t, rt = badd(t1, rt1, t2, rt2)
                nv, rnv = bmul(det, rdet, t, rt)
                chis.append(ch)
                rchis.append(rch)
                ns.append(nv)
                rns.append(rnv)
            return tuple(np.array(x).reshape(shape) for x in (chis, rchis, ns, rns))
        # no rank-one factors: each operator's own tick matrix (d + 1 enclosures)
        parts = []
        for Mj, _ in self._refs:
            X, G = points(Mj)
            W = np.broadcast_to(self._c.astype(complex), (sf.size, 1, nt))
            parts.append(similar(np.abs(Mj), X, G, W, beta[..., None], rbeta[..., None]))
        det, rdet, Z, rZ, _ = enclose(*(np.concatenate(x) for x in zip(*parts)))
        nv, rnv = bmul(det, rdet, Z[:, 0, 0], rZ[:, 0, 0])     # n = det Y c' Y^-1 beta
        return det.reshape(shape), rdet.reshape(shape), nv.reshape(shape), rnv.reshape(shape)

    def _product_bounded(self, phi):
        r"""Ascending coefficients ``(a, b)`` (S, K) of the family and bounds
        ``(ea, eb)`` (K,) of ``sum_alpha |error|`` per power (module
        docstring, "Rounding", steps 3-4)."""
        from .verified_det import _U, _c, _cmm, _gamma, _up

        chis, rchis, ns, rns = self._circle_bounded(phi)
        st = self._st_tick
        N, d = st.sensor_ticks, self.d
        K = chis.shape[1]
        sx = _simplex(self.n1, d)
        S = sx["deg"].shape[0]
        Dc, Dn = chis[1:] - chis[0], ns[1:] - ns[0]          # (d, K, N)
        rDc = _up(rchis[1:] + rchis[0] + _U * np.abs(Dc), 3)
        rDn = _up(rns[1:] + rns[0] + _U * np.abs(Dn), 3)
        e0, e1 = chis[0] + 0.5 * Dc.sum(axis=0), 0.5 * Dc    # u in [-1, 1]
        f0, f1 = ns[0] + 0.5 * Dn.sum(axis=0), 0.5 * Dn
        g_d = _gamma(d + 2)
        re0 = _up(rchis[0] + 0.5 * rDc.sum(axis=0)
                  + g_d * (np.abs(chis[0]) + 0.5 * np.abs(Dc).sum(axis=0)), 4)
        rf0 = _up(rns[0] + 0.5 * rDn.sum(axis=0)
                  + g_d * (np.abs(ns[0]) + 0.5 * np.abs(Dn).sum(axis=0)), 4)
        re1, rf1 = 0.5 * rDc, 0.5 * rDn

        def mul(F, c0, c1):
            G = F * c0[None]
            for i in range(d):
                G = G + c1[i][None] * _times_u(F, sx, i)
            return G

        P = np.zeros((S, K), dtype=complex)
        P[0] = 1.0
        Q = np.zeros_like(P)
        Pa, Qa = np.abs(P), np.zeros((S, K))           # majorants of the computed factors
        Ph, Qh = Pa.copy(), Qa.copy()                  # ... of the factors' balls
        ae0, ae1, af0, af1 = np.abs(e0), np.abs(e1), np.abs(f0), np.abs(f1)
        he0, he1, hf0, hf1 = ae0 + re0, ae1 + re1, af0 + rf0, af1 + rf1
        for k in range(N):
            Q = mul(Q, e0[:, k], e1[:, :, k]) + mul(P, f0[:, k], f1[:, :, k])
            P = mul(P, e0[:, k], e1[:, :, k])
            Qa = mul(Qa, ae0[:, k], ae1[:, :, k]) + mul(Pa, af0[:, k], af1[:, :, k])
            Pa = mul(Pa, ae0[:, k], ae1[:, :, k])
            Qh = mul(Qh, he0[:, k], he1[:, :, k]) + mul(Ph, hf0[:, k], hf1[:, :, k])
            Ph = mul(Ph, he0[:, k], he1[:, :, k])
        gA, gB = _gamma(N * (d + 6)), _gamma(N * (2 * d + 8))
        errP = _up((Ph / (1.0 - gA) - Pa / (1.0 + gA)) + _gamma(N * (d + 5)) * Pa / (1.0 - gA), 8)
        errQ = _up((Qh / (1.0 - gB) - Qa / (1.0 + gB))
                   + _gamma(N * (2 * d + 7)) * Qa / (1.0 - gB), 8)
        errP, errQ = np.maximum(errP, 0.0), np.maximum(errQ, 0.0)
        sigma = -1.0 if ((N - 1) * self._refs[0][0].shape[-1]) % 2 else 1.0
        Lp = st.frame_line
        # c_m = (1/K) sum_j v_j z_j^{-m}: the DFT as a matrix of exact powers
        # z_j^e = e^{i (e phi + 2 pi (e j mod K) / K)} (module docstring, step 4)
        mm = np.arange(K)
        jj = np.arange(K)

        def dft(e0_):
            e = (e0_ - mm)[:, None]                                   # (K, 1) exponents
            ang = e * phi + 2.0 * math.pi * np.mod(e * jj[None], K) / K
            delta = 64.0 * _U * (2.0 * math.pi + np.abs(e * phi).max())
            return np.exp(1j * ang), delta                            # (m, j)

        Va, da = dft(Lp)
        Vb, db = dft(-1)
        cK = _c(K)
        sa = sigma / K
        sb = -self._s_e * sigma / (N * K)
        a = _cmm(P, Va.T) * sa
        b = _cmm(Q, Vb.T) * sb
        aP, aQ = np.abs(P), np.abs(Q)
        rowP, rowQ = aP.sum(axis=1), aQ.sum(axis=1)                   # sum_j |P_j|
        eaj = _up(cK * (aP @ np.abs(Va).T) + (da * rowP)[:, None]
                  + ((1.0 + da) * errP.sum(axis=1))[:, None], 2 * K + 8)
        ebj = _up(cK * (aQ @ np.abs(Vb).T) + (db * rowQ)[:, None]
                  + ((1.0 + db) * errQ.sum(axis=1))[:, None], 2 * K + 8)
        ea = _up(abs(sa) * eaj.sum(axis=0) + 2.0 * _U * np.abs(a).sum(axis=0), S + 4)
        eb = _up(abs(sb) * ebj.sum(axis=0) + 4.0 * _U * np.abs(b).sum(axis=0), S + 4)
        return a, b, ea, eb

    def _node_values(self, ops):
        phi1 = 0.5 * math.pi / (1.0 + self._st_tick.n_states) * 0.5
        phi2 = phi1 * 2.6
        a1, b1, mag = self._values_at(ops, phi1)
        a2, b2, _ = self._values_at(ops, phi2)
        n = a1.shape[-1] - 1
        floor = 8 * (n + 1) * _EPS * mag[..., None]
        ea = _SAFETY * (np.abs(a1 - a2) + np.abs(a1.imag)) + floor
        eb = _SAFETY * (np.abs(b1 - b2) + np.abs(b1.imag)) + floor
        a, b = a1.real[..., ::-1].copy(), b1.real[..., ::-1].copy()   # descending
        a[..., 0] = 1.0  # monic (exact)
        return a, b, ea[..., ::-1], eb[..., ::-1]

    def _reference(self, kw, kd):
        from symbolic.plants import characteristic_coefficients

        ref = characteristic_coefficients(self.task, self.user, k_d=kd, method="det", **kw)
        return ref, 1e3 * (ref.size) * _EPS * max(1.0, float(np.abs(ref).max()))
