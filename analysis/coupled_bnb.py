r"""Certified operator boxes on coupled ``m x m`` fixtures: branch and bound
with the gain as one more axis (issues 13 and 14).

The scalar loops' branch and bound (:mod:`analysis.robust_bnb`) needs the
characteristic polynomial affine in ``g = k_d / (1 - k_d)``.  In the ``m x m``
loop the fixture's ``m`` error inputs make it of degree ``m`` in ``g``, and
the operator (the same arm on every component, through the human's
coefficient matrix) of degree ``m`` per axis at the tick rate, ``m N`` with
``N`` ticks a camera frame (:mod:`analysis.coupled_box`).  So here ``g`` is
an axis of the family like the operator's:

.. math::

    p(z; u) = \sum_\alpha T_\alpha(u)\, c_\alpha(z), \qquad
    u = (q_1, \dots, q_d, g) \in [-1, 1]^{d + 1}\ \text{(scaled)},

a Chebyshev series of total degree ``2 m`` at the tick rate (the
characteristic polynomial is ``det(zI - M_r) det(I_2m - X(q, g))`` with
``X`` affine in ``(q, g)``: ``m`` rows from the operator, ``m`` from the
gain), interpolated on the ``(2 m + 1)^(d + 1)`` Chebyshev grid and packed
on the total-degree simplex (:mod:`analysis.robust_bnb`: terms above the
total degree join the rounding bound; checked against the closed loop at
random points), with ``g`` over the candidate piece ``[g(lo + tol), g(hi -
tol)]``.  The coefficients at each
node are the determinants of the ``m x m`` closed loop
(:func:`symbolic.fixture_mimo.fixture_mimo_arrays`) at ``n + 1`` points of a
circle (an inverse DFT), each determinant enclosed rigorously
(:func:`analysis.verified_det.enclose`) and the DFT's rounding bounded
(:meth:`_CoupledFamily._values`; audit13: before, 16 times the difference of
two evaluations on rotated point sets, estimated): every rounding of the
evaluation is bounded for the closed-loop matrices as computed
(:func:`symbolic.fixture_mimo.fixture_mimo_arrays` in float64; their
construction from the model's parameters is not covered, ``rounding =
"computed"``).  Zero exclusion on the unit circle over the
cells of ``u`` is :func:`analysis.robust_bnb._inner` with no separate gain
(its zonotopes carry ``g`` as a generator); a cell that fails is split along
the axis its test names.  The set of ``(q, g)`` is connected and ``p`` monic
of one degree, so with one member Schur stable (eigenvalues at the box's
centre and the piece's middle) and no member with a root on the circle,
every member is stable.

Counterexamples: a failing cell no larger than 1/32 of the box on every
axis (the gain's too) has its centre operator's exact set computed (at most
:data:`_MAX_COUNTER` a piece)
(:func:`analysis.coupled.coupled_kd_intervals`); a crossing of it inside the
piece cuts the piece there (the longer side kept: a loss only), and the
operator becomes that end's worst.  So every interior end is a crossing of
a real operator, and ``[lo + tol, hi - tol]`` is proved for the whole box.

Work: ``(2 m N + 1)^(d + 1)`` nodes, each an ``n x n`` determinant at ``2 (n
+ 1)`` points; above :data:`MAX_NODES` nodes the caller reports the sampled
operators, NOT certified (the caller runs it at the tick rate only,
:mod:`analysis.coupled_box`).
"""

from __future__ import annotations

import math

import numpy as np

from .robust_bnb import NoFamily, _Family, _cell_parts, _inner, _refine

__all__ = ["MAX_NODES", "certify_box_piece", "node_count"]

#: Most interpolation nodes of one family (each an ``n x n`` determinant at
#: ``2 (n + 1)`` points): three operator axes and the gain at the tick rate,
#: ``5^4``.
MAX_NODES = 625

#: Most operator-gain cells of one piece (bounded work).
_MAX_CELLS = 20000

#: Smallest cell (relative to the box) before it is undecided.
_MIN_CELL = 1e-9

#: Most counterexample searches (exact sets) per piece.
_MAX_COUNTER = 8

#: A failing cell this small (relative, every axis) is searched for a
#: counterexample at its centre.
_COUNTER_SIZE = 1.0 / 32.0



def node_count(m, N, d):
    """Interpolation nodes of a box with ``d`` operator axes: ``(2 m N + 1)^(d + 1)``."""
    return (2 * m * N + 1) ** (d + 1)


class _CoupledFamily(_Family):
    """``p(z; u)`` on ``u in [-1, 1]^(d + 1)`` (module docstring); ``b = 0``."""

    source = ("determinants of the m x m closed loop at points of a circle, exact in the "
              "operator and the gain (Chebyshev interpolation; evaluation rounding bounded by "
              "verified determinants, the closed-loop matrices as computed)")

    def __init__(self, fixture, user, design, axes, box, g_range, deg):
        self.fx, self.user, self.design = fixture, user, dict(design)
        self.task = fixture
        self.axes = tuple(axes) + ("g",)
        self.box = {a: tuple(map(float, box[a])) for a in axes}
        self.box["g"] = (float(g_range[0]), float(g_range[1]))
        d = len(self.axes)
        self.d, self.n1, self.N = d, deg + 1, deg
        # the base class's interpolation on the (deg + 1)^d Chebyshev grid,
        # packed on the total-degree simplex (terms above the total degree
        # join the rounding bound: robust_bnb._Family._chebyshev)
        Ca, Cb, ea, eb = self._chebyshev()
        self.K = self.K_full = Ca.shape[-1]
        self.k = np.arange(self.K, dtype=float)
        self.Ca, self.Cb, self.ea, self.eb = Ca, Cb, ea, eb
        self.tail_a = self.tail_b = 0.0
        self._check()

    def _closed(self, flat):
        """Closed-loop matrices at flat operator arrays (name -> (P,))."""
        from symbolic.fixture_mimo import fixture_mimo_arrays

        P = flat["g"].shape[0]
        arm = [k for k in ("arm_mass", "arm_damping", "arm_stiffness") if k in flat]
        keys = np.stack([flat[k] for k in arm], axis=1) if arm else np.zeros((P, 0))
        uniq, inv = np.unique(keys, axis=0, return_inverse=True)
        inv = np.asarray(inv).reshape(-1)
        out = None
        for gi, row in enumerate(uniq):  # the arm keywords are scalars in the plant
            sel = np.nonzero(inv == gi)[0]
            kw = dict(self.design, **{k: float(v) for k, v in zip(arm, row)})
            g = flat["g"][sel]
            kw["k_d"] = g / (1.0 + g)
            if "human_gain" in flat:
                kw["human_gain"] = flat["human_gain"][sel]
            A = fixture_mimo_arrays(self.fx, self.user, kind="closed", **kw).A
            A = np.broadcast_to(A, (sel.size,) + A.shape[-2:])
            if out is None:
                out = np.empty((P,) + A.shape[-2:])
            out[sel] = A
        return out

    @staticmethod
    def _values(A, phi):
        """Ascending coefficients of ``det(zI - A)`` from ``n + 1`` points
        ``z_j = e^{i (phi + 2 pi j / (n + 1))}`` and a rigorous bound of their
        error (per coefficient), for the matrices ``A`` as computed.

        Each value by :func:`analysis.verified_det.enclose` (an exact
        similarity by powers of 2 first; the points within ``delta = 64 u (2
        pi + |phi|)`` of the exact ones, a diagonal perturbation), the
        coefficients ``c_m = (1/K) sum_j v_j z_j^{-m}`` by a matrix of powers
        ``z_j^{-m} = e^{-i (m phi + 2 pi (m j mod K) / K)}`` (each within
        ``64 u (2 pi + m |phi|)``) and :func:`analysis.verified_det._cmm`'s
        inner-product bound (audit13: before, 16 times the difference of two
        evaluations)."""
        from scipy.linalg import matrix_balance

        from .verified_det import _U, _c, _cmm, _up, enclose

        n = A.shape[-1]
        K = n + 1
        P = A.shape[0]
        jj = np.arange(K)
        z = np.exp(1j * (phi + 2 * math.pi * jj / K))
        delta = 64.0 * _U * (2.0 * math.pi + abs(phi))
        eye = np.eye(n)
        vals = np.empty((P, K), dtype=complex)
        rad = np.empty((P, K))
        step = max(1, int(2e5 // max(1, K * n * n)))
        for s0 in range(0, P, step):
            As = A[s0:s0 + step]
            dsc = np.ones(As.shape[:1] + (n,))
            for i, Ai in enumerate(As):
                _, (d_, _) = matrix_balance(np.abs(Ai), permute=False, separate=True)
                dsc[i] = np.exp2(np.round(np.log2(d_)))
            X = z[None, :, None, None] * eye - As[:, None]
            G = _up((delta + _U * np.abs(np.diagonal(X, axis1=-2, axis2=-1)))[..., None]
                    * eye, 3)
            sc = (dsc[:, None, None, :] / dsc[:, None, :, None])      # D^-1 X D
            X = (X * sc).reshape(-1, n, n)
            G = (G * sc).reshape(-1, n, n)
            det, rdet, _, _, _ = enclose(X, G, None, None, None)
            vals[s0:s0 + step] = det.reshape(-1, K)
            rad[s0:s0 + step] = rdet.reshape(-1, K)
        mm = np.arange(K)[:, None]
        Vm = np.exp(-1j * (mm * phi + 2 * math.pi * np.mod(mm * jj[None], K) / K))
        dV = 64.0 * _U * (2.0 * math.pi + (K - 1) * abs(phi))
        c = _cmm(vals, Vm.T) / K
        av = np.abs(vals)
        err = _up((_c(K) * (av @ np.abs(Vm).T) + (dV * av.sum(axis=1))[:, None]
                   + ((1.0 + dV) * rad.sum(axis=1))[:, None]) / K
                  + _U * np.abs(c), 2 * K + 8)
        return c, err

    def _node_values(self, ops):
        shape = np.shape(next(iter(ops.values())))
        flat = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in ops.items()}
        A = self._closed(flat)
        n = A.shape[-1]
        phi = 0.25 * math.pi / (1.0 + n)
        c, err = self._values(A, phi)
        a = c.real[:, ::-1].copy()   # descending
        a[:, 0] = 1.0                 # monic (exact)
        a = a.reshape(shape + (n + 1,))
        err = err[:, ::-1].reshape(shape + (n + 1,))
        return a, np.zeros_like(a), err, np.zeros_like(err)

    def _check(self):
        """The interpolant against the closed loop at random points (a
        misfit: not of the stated degree, no certificate)."""
        rng = np.random.default_rng(20261217)
        u = rng.uniform(-1, 1, size=(3, self.d))
        a, _ = self.at(u)
        ops = {ax: np.array([float(self._phys(i, row[i])) for row in u])
               for i, ax in enumerate(self.axes)}
        ref, _, rerr, _ = self._node_values(ops)
        scale = np.abs(ref).max(axis=1, keepdims=True)
        if np.any(np.abs(ref - a) > 1e-9 * scale + 1e3 * self.ea[None] + rerr):
            raise NoFamily("the interpolated m x m family misses the closed loop's "
                           f"coefficients (largest difference {np.abs(ref - a).max():.3g})")

    def operator_of(self, u):
        return {a: float(self._phys(i, u[i])) for i, a in enumerate(self.axes[:-1])}


def _g(kd):
    return math.inf if kd >= 1.0 else kd / (1.0 - kd)


def _kd(g):
    return g / (1.0 + g)


def _descend(fam, op, x, upper, crossings_of, a_kd, b_kd, budget=12):
    """Coordinate descent of a counterexample's crossing over the box (each
    step one exact set; steps 1/4 of the box, halved, clipped to its faces):
    the lowest upper crossing (or highest lower one) found, with its
    operator, so that a cut reaches a worst vertex or an interior minimum in a
    few steps instead of one cell centre at a time."""
    axes = list(op)
    lo_b = {a: fam.box[a][0] for a in axes}
    hi_b = {a: fam.box[a][1] for a in axes}
    step = {a: 0.25 * (hi_b[a] - lo_b[a]) for a in axes}
    used = 0
    while used < budget and max(step.values()) > 1e-6 * max(
            hi_b[a] - lo_b[a] for a in axes):
        moved = False
        for a in axes:
            for sgn in (1.0, -1.0):
                if used >= budget:
                    break
                trial = dict(op, **{a: min(hi_b[a], max(lo_b[a], op[a] + sgn * step[a]))})
                if trial[a] == op[a]:
                    continue
                used += 1
                xs = [v for v in crossings_of(trial) if a_kd < v < b_kd]
                if not xs:
                    continue
                v = min(xs) if upper else max(xs)
                if (v < x) if upper else (v > x):
                    op, x, moved = trial, v, True
                    break
        if not moved:
            step = {a: 0.5 * h for a, h in step.items()}
    return op, x


def certify_box_piece(fixture, user, design, axes, box, piece, tol, deg, crossings_of):
    """Certify one candidate piece ``dict(lo, hi, lo_closed, worst_lo,
    worst_hi)`` for the whole box (module docstring).

    ``crossings_of(operator) -> list of k_d`` gives the exact unit-circle
    crossings of one operator (its stable set's interior ends).  Returns the
    piece (cut by counterexamples; None when it vanished) with ``certified``,
    ``undecided`` (sub-boxes) and ``cells``.
    """
    from ._common import _spectral_radius

    lo, hi = float(piece["lo"]), float(piece["hi"])
    lo_closed = bool(piece["lo_closed"]) and lo == 0.0
    worst_lo, worst_hi = piece["worst_lo"], piece["worst_hi"]
    a_kd = 0.0 if lo_closed else lo + tol
    b_kd = hi - tol
    if b_kd <= a_kd:
        return None
    g_lo, g_hi = _g(a_kd), _g(b_kd)
    fam = _CoupledFamily(fixture, user, design, axes, box, (g_lo, g_hi), deg)
    D = fam.d
    k = fam.k

    def scaled(g):
        return -1.0 + 2.0 * (g - g_lo) / (g_hi - g_lo)
    cap_lo, cap_hi = -1.0, 1.0
    todo_lo, todo_hi = np.full((1, D), -1.0), np.full((1, D), 1.0)
    n_cells, n_counter, undecided, tried = 0, 0, [], set()
    while todo_lo.shape[0]:
        # cells outside the (cut) piece are dropped, the rest clipped to it
        keep = (todo_hi[:, -1] > cap_lo) & (todo_lo[:, -1] < cap_hi)
        todo_lo, todo_hi = todo_lo[keep], todo_hi[keep]
        todo_lo[:, -1] = np.maximum(todo_lo[:, -1], cap_lo)
        todo_hi[:, -1] = np.minimum(todo_hi[:, -1], cap_hi)
        if not todo_lo.shape[0]:
            break
        take = min(32, todo_lo.shape[0])
        clo, chi = todo_lo[:take], todo_hi[:take]
        todo_lo, todo_hi = todo_lo[take:], todo_hi[take:]
        n_cells += take
        Ta, Tb, ea, eb = fam.sub(clo, chi)
        ok, score = _inner(_cell_parts(Ta, Tb, ea, eb, D, k), 0.0, 0.0, k)
        new_lo, new_hi = [], []
        for i in np.nonzero(~ok)[0]:
            width = chi[i] - clo[i]
            if np.all(width <= 2 * _COUNTER_SIZE) and n_counter < _MAX_COUNTER:
                op = fam.operator_of(0.5 * (clo[i] + chi[i]))
                key = tuple(round(v, 12) for v in op.values())
                if key not in tried:
                    tried.add(key)
                    n_counter += 1
                    for x in crossings_of(op):
                        if a_kd < x < b_kd:  # a counterexample: cut, keep the longer side
                            upper = x - a_kd >= b_kd - x
                            op, x = _descend(fam, op, x, upper, crossings_of, a_kd, b_kd)
                            if upper:
                                hi, worst_hi = x, op
                            else:
                                lo, worst_lo, lo_closed = x, op, False
                            a_kd = 0.0 if (lo_closed and lo == 0.0) else lo + tol
                            b_kd = hi - tol
                            if b_kd <= a_kd:
                                return None
                            cap_lo, cap_hi = scaled(_g(a_kd)), scaled(_g(b_kd))
            if clo[i, -1] >= cap_hi or chi[i, -1] <= cap_lo:
                continue  # cut away
            _refine(clo[i], chi[i], score[i], n_cells + todo_lo.shape[0] > _MAX_CELLS,
                    undecided, new_lo, new_hi, min_cell=_MIN_CELL)
        if new_lo:
            todo_lo = np.concatenate([todo_lo, np.array(new_lo)])
            todo_hi = np.concatenate([todo_hi, np.array(new_hi)])
    if hi - lo <= 2 * tol:
        return None
    # one member stable: the box's centre at the piece's middle (eigenvalues)
    centre = {a: 0.5 * (box[a][0] + box[a][1]) for a in axes}
    mid = 0.5 * (a_kd + b_kd)
    A = fam._closed({**{a: np.array([v]) for a, v in centre.items()},
                     "g": np.array([_g(mid)])})
    member = float(_spectral_radius(A)[0])
    boxes = [{a: (float(fam._phys(i, lo_[i])), float(fam._phys(i, hi_[i])))
              for i, a in enumerate(axes)} for lo_, hi_ in undecided]
    return dict(lo=lo, hi=hi, lo_closed=bool(lo_closed and lo == 0.0), worst_lo=worst_lo,
                worst_hi=worst_hi, certified=(not undecided) and member < 1.0,
                undecided=boxes, cells=n_cells, counterexamples=n_counter,
                member_radius=member, source=fam.source)
