r"""Certified stability decisions over populations of sampled closed loops.

:func:`decide_stability` answers "is every root of the closed loop's
characteristic polynomial strictly inside the unit circle?" for many
parameter points at once (a Monte Carlo population of operators), with a
proof per point, without the spectral radius:

* **the count** (:func:`_unit_circle_count`): the argument principle on the
  unit circle over a *box* of real polynomials (centre coefficients and
  half-widths), the centre sampled at ``K`` roots of unity by one real FFT
  (the lower half circle; the upper half is its mirror image for real
  coefficients).  Between two samples every polynomial of the box stays
  within ``delta`` (a Lipschitz bound plus the half-widths plus Higham's
  FFT error bound) of the sample; when every sample exceeds ``delta`` in
  modulus, no polynomial of the box vanishes on the circle, the argument
  changes by less than ``pi`` along each arc, and the winding number is
  the sum of the quadrant changes of consecutive samples (the direction of
  a two-quadrant change from the sign of their cross product).  The box is
  decided when that holds for the polynomial or its reversal; it is
  *stable* when the count inside equals the degree, *unstable* otherwise
  (a zero outside, none on the circle).
* **the family** (the lifted path loop with the operator, ``N > 1``, no
  arm): ``P(z) = z^{L'} p_0(z) + T a\, Q(z)`` with ``p_0`` and ``Q``
  polynomials in ``T h`` with exact integer tables
  (:func:`symbolic.plants._lifted_coefficients`), so the coefficients of a
  box ``[T h] x [T a]`` have a centre and a rigorous half-width (each
  monomial ``(T h)^k`` and ``T a (T h)^k`` is monotone on a box that does
  not contain zero, so its range is taken at the corners).  The samples of
  one delay are boxed on nested grids in ``(log |T h|, log |T a|)``: a box
  whose count is certified decides all its samples at once; the others
  are split, down to single points (a point is a box of relative width
  ``1e-14`` about the computed ``(T h, T a)``).
* **any other model** (the cone, the arm): each sample is a point, its
  coefficients from :func:`symbolic.plants._structure_coefficients` with
  their rounding bound.

Samples that no certificate decides (a root within the rounding level of
the circle, or a model without a closed form or a rounding bound) take the
eigenvalues of their closed-loop matrices (:func:`symbolic.plant_arrays`):
``rho < 1`` decides them, NOT certified, and they are counted.

References: P. Henrici, Applied and Computational Complex Analysis I
(1974), the argument principle; N. J. Higham, Accuracy and Stability of
Numerical Algorithms, 2nd ed. (2002), sec. 24.1 (FFT error bound).
"""

from __future__ import annotations

import math

import numpy as np

from . import polyprofile as _prof

__all__ = ["decide_stability", "StabilityDecision"]

#: Unit roundoff.
_U = np.finfo(float).eps / 2

#: Relative half-width of a point box about its computed ``(T h, T a)``.
_POINT_REL = 1e-14


def _quadrants(v):
    """Quadrant index 0..3 of complex samples (half-open, counter-clockwise)."""
    re, im = v.real, v.imag
    low = (im < 0) | ((im == 0) & (re < 0))
    return np.where(low, 3 - (re < 0), (re <= 0)).astype(np.int8)


def _arc_steps(va, vb, qa=None, qb=None):
    """Quadrant changes from ``va`` to ``vb`` (elementwise), in ``[-2, 2]``.

    Valid when the argument changes by less than ``pi`` from ``va`` to
    ``vb`` (a two-quadrant change is signed by the cross product).  Returns
    ``(steps, ok)``; ``ok`` is False for a two-quadrant change with a zero
    cross product (opposite samples: the change is not below ``pi``).
    ``qa``, ``qb``: the quadrants of ``va``, ``vb`` if known.
    """
    if qa is None:
        qa, qb = _quadrants(va), _quadrants(vb)
    dq = (qb - qa) % 4
    steps = np.where(dq == 3, -1, dq).astype(np.int64)
    ok = np.ones(steps.shape, dtype=bool)
    two = dq == 2
    if two.any():
        a, b = va[two], vb[two]
        cross = a.real * b.imag - a.imag * b.real
        steps[two] = np.where(cross > 0, 2, -2)
        ok[two] = cross != 0
    return steps, ok


def _horner(b, rows, z):
    """``p(z)`` and ``z p'(z)`` of ascending coefficients ``b[rows]``, elementwise."""
    acc = b[rows, -1].astype(complex)
    der = np.zeros_like(acc)
    for j in range(b.shape[1] - 2, -1, -1):
        der = der * z + acc
        acc = acc * z + b[rows, j]
    return acc, der * z


#: Sub-arcs per refined arc, refinement rounds, failing arcs a row may refine
#: (a row with more is not certified), points evaluated in one refinement
#: pass (a larger set of open arcs is split by rows: a memory bound only, a
#: row's result does not depend on the others).
_SPLIT, _ROUNDS, _MAX_ARCS, _MAX_OPEN = 16, 6, 4096, 1 << 18


def _unit_circle_count(a, dev, K=None):
    r"""Zeros inside the unit circle, certified over boxes of real polynomials.

    Parameters
    ----------
    a : ndarray (m, nd + 1)
        Ascending real coefficients of the centre polynomials.
    dev : ndarray (m, nd + 1)
        Half-widths ``>= 0``: the box holds every polynomial with
        ``|c_j - a_j| <= dev_j``.
    K : int, optional
        Base samples on the circle (a power of two ``>= 2 (nd + 1)``;
        default the smallest one).

    Returns
    -------
    count : ndarray of int (m,)
        Zeros inside ``|w| < 1`` of every polynomial of the box (valid where
        ``ok``).
    ok : ndarray of bool (m,)
        Certified: no polynomial of the box vanishes on the circle and its
        winding number is proved.

    Notes
    -----
    Each row is taken forward or reversed (``w^nd q(1/w)``, whose zeros
    inside are the zeros of ``q`` outside), whichever has the smaller
    ``M = sum_j j (|b_j| + dev_j)``, a bound on the derivative of every box
    polynomial along the circle (``b`` the coefficients so oriented).  The
    centre ``p`` is sampled at ``K`` roots of unity on the lower half circle
    by one real FFT (the upper half is the mirror image).  With ``D =
    sum_j dev_j`` (the box's spread) and ``e`` the sampling error
    (Higham's FFT bound ``10 log2 K sqrt(K) u sum |b_j|`` or the Horner bound
    ``8 (nd + 2) u sum |b_j|``, whichever is larger, plus ``4 u M`` for the
    rounding of the points), an arc of length ``h`` between samples ``v,
    v'`` is proved when either

    .. math:: |v| + |v'| > M h + 2 D + 4 e

    (the image of the arc under every box polynomial ``q`` lies in the
    ellipse with foci ``q(w), q(w')`` and axis sum ``M h``, which then
    excludes 0; ``4 e``: the same for the points within ``e`` of the
    centre's chord), or, with the sampled derivative ``d = w p'(w)`` at one
    end (error ``e_1``), ``M_2 = sum_j j^2 (|b_j| + dev_j)`` and ``D_1 =
    sum_j j dev_j``,

    .. math:: |v| > D + 2 e + (|d| + e_1 + D_1) h + M_2 h^2 / 2

    (Taylor's bound: the arc's image lies in a disc about ``v`` that
    excludes 0).  Then no box polynomial vanishes on the circle, so all
    have the winding number of the centre ``p``; and the computed samples'
    polygon is homotopic to ``p``'s without passing through 0, so the sum of
    its principal argument changes is that winding number.  Arcs not
    proved are split into ``_SPLIT`` sub-arcs (the centre and its
    derivative evaluated there by Horner's rule) up to ``_ROUNDS`` times; a
    row is certified when every arc is.  The winding number is the sum of
    the quadrant changes over the arcs (each below ``pi``; P. Henrici,
    Applied and Computational Complex Analysis I, 1974, the argument
    principle).
    """
    m, n1 = a.shape
    nd = n1 - 1
    if m == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
    if K is None:
        K = 1 << max(3, int(math.ceil(math.log2(2 * n1))))
    if K < 2 * n1:
        raise ValueError(f"K={K} must be at least 2 (degree + 1) = {2 * n1}")
    j = np.arange(n1, dtype=float)
    A = np.abs(a)
    fac = max(10.0 * math.log2(K) * math.sqrt(K), 8.0 * (nd + 2)) * _U
    with np.errstate(all="ignore"):
        Ad = A + dev
        m_fwd, m_rev = Ad @ j, Ad @ (nd - j)
        rev = m_rev < m_fwd
        b = np.where(rev[:, None], a[:, ::-1], a)
        M = np.where(rev, m_rev, m_fwd) * (1.0 + 1e-12)
        Dsum = dev.sum(axis=1)
        eps = (fac * A.sum(axis=1) + 4.0 * _U * M) * (1.0 + 1e-12)
        E = (2.0 * Dsum + 4.0 * eps) * (1.0 + 1e-12)  # the ellipse test's margin
        v = np.fft.rfft(b, n=K, axis=1)  # p(exp(-2 pi i l / K)), l = 0..K/2
        if _prof._REC is not None:  # the real FFT, |v| and the arc test
            _prof.work("fft", m * K * math.log2(K) / 2, 1)
            _prof.work("f", v.size, 1)
            _prof.work("r", 3 * v.size, 3)
        av = np.abs(v)
        h = 2.0 * np.pi / K
        good = (av[:, :-1] + av[:, 1:]) > ((M * h + E) * (1.0 + 1e-12))[:, None]
    q = _quadrants(v)
    steps, sok = _arc_steps(v[:, :-1], v[:, 1:], q[:, :-1], q[:, 1:])
    good &= sok
    turns = np.where(good, steps, 0).sum(axis=1)
    row_ok = np.isfinite(M) & np.isfinite(E) & np.isfinite(eps)
    r, l = np.nonzero(~good)
    if r.size:
        rows = np.unique(r)
        # derivative data of the rows with open arcs (Taylor's bound)
        bd = b[rows]
        devb = np.where(rev[rows, None], dev[rows, ::-1], dev[rows])
        with np.errstate(all="ignore"):
            D1 = np.zeros(m)
            M2 = np.zeros(m)
            e1 = np.zeros(m)
            D1[rows] = devb @ j
            M2[rows] = ((np.abs(bd) + devb) @ (j * j)) * (1.0 + 1e-12)
            e1[rows] = (fac * (np.abs(bd) @ j) + 4.0 * _U * M2[rows]) * (1.0 + 1e-12)
            dv = np.zeros_like(v)
            dv[rows] = np.fft.rfft(bd * j, n=K, axis=1)
        # open arcs: row, start angle (clockwise from 1, as the FFT), length;
        # a work stack of arc sets, each refined round by round; a set whose
        # next round would exceed the budget (_MAX_OPEN points) is split by
        # rows first, so a row's result never depends on the other rows
        # (every operation below is per arc or per row)
        k = np.arange(1, _SPLIT)
        stack = [(r, -h * l.astype(float), h, v[r, l], v[r, l + 1], dv[r, l],
                  dv[r, l + 1], 0)]
        while stack:
            r, th0, hh, va, vb, dva, dvb, rnd = stack.pop()
            if r.size == 0:
                continue
            if rnd > _ROUNDS:  # arcs left unproved after the last round
                row_ok[r] = False
                continue
            if rnd and r.size * _SPLIT > _MAX_OPEN:
                rows_s = np.unique(r)
                if rows_s.size > 1:  # the budget: half the rows at a time
                    half = np.isin(r, rows_s[: rows_s.size // 2])
                    for part in (half, ~half):
                        stack.append((r[part], th0[part], hh, va[part], vb[part],
                                      dva[part], dvb[part], rnd))
                    continue
            if rnd == 0:  # the base arcs, by Taylor's bound only
                hs = hh
                pa, pb, da, db = va[:, None], vb[:, None], dva[:, None], dvb[:, None]
            else:
                hs = hh / _SPLIT
                th = th0[:, None] - hs * k[None, :]
                vi, di = _horner(b, np.repeat(r, _SPLIT - 1), np.exp(1j * th).ravel())
                vi, di = vi.reshape(th.shape), di.reshape(th.shape)
                pts = np.concatenate([va[:, None], vi, vb[:, None]], axis=1)
                dps = np.concatenate([dva[:, None], di, dvb[:, None]], axis=1)
                pa, pb, da, db = pts[:, :-1], pts[:, 1:], dps[:, :-1], dps[:, 1:]
            with np.errstate(all="ignore"):
                slack = 1.0 + 1e-12
                lin = ((e1[r] + D1[r]) * hs + M2[r] * hs * hs / 2.0
                       + 2.0 * eps[r] + Dsum[r])[:, None]
                apa, apb = np.abs(pa), np.abs(pb)
                g = (apa + apb) > ((M[r] * hs + E[r]) * slack)[:, None]
                g |= apa > (np.abs(da) * hs + lin) * slack
                g |= apb > (np.abs(db) * hs + lin) * slack
            qa, qb = _quadrants(pa), _quadrants(pb)
            st, sk = _arc_steps(pa, pb, qa, qb)
            g &= sk
            np.add.at(turns, r, np.where(g, st, 0).sum(axis=1))
            ri, si = np.nonzero(~g)
            rr = r[ri]
            cnt = np.bincount(rr, minlength=m)
            row_ok &= cnt <= _MAX_ARCS      # a row with too many open arcs fails
            keep = row_ok[rr]
            ri, si = ri[keep], si[keep]
            th_n = th0[ri] - hs * si if rnd else th0[ri]
            stack.append((r[ri], th_n, hs, pa[ri, si], pb[ri, si], da[ri, si],
                          db[ri, si], rnd + 1))
    ok = row_ok & (turns % 2 == 0)
    cnt = -(turns // 2)  # clockwise over the lower half: minus half the winding
    count = np.where(rev, nd - cnt, cnt)
    return count, ok


def _decide_points(a, dev, nd):
    """Stable / decided of boxes: ``(stable, ok)``.

    Rows undecided at the base sampling are tried once more with 64 times
    the base samples (a box whose spread needs short arcs everywhere).
    """
    count, ok = _unit_circle_count(a, dev)
    retry = np.flatnonzero(~ok)
    if retry.size:
        K = 1 << max(3, int(math.ceil(math.log2(2 * (nd + 1)))))
        c2, ok2 = _unit_circle_count(a[retry], dev[retry], 64 * K)
        count[retry] = c2
        ok[retry] = ok2
    return ok & (count == nd), ok


class StabilityDecision:
    """Certified stability of sampled closed loops (:func:`decide_stability`).

    Attributes
    ----------
    stable : ndarray of bool
        All closed-loop poles strictly inside the unit circle.
    certified : ndarray of bool
        Decided by the certified count; the others by eigenvalues
        (``rho < 1``), NOT certified.
    n_undecided : int
        ``(~certified).sum()``.
    method : str
    """

    __slots__ = ("stable", "certified", "n_undecided", "method")

    def __init__(self, stable, certified, method):
        self.stable = stable
        self.certified = certified
        self.n_undecided = int(certified.size - np.count_nonzero(certified))
        self.method = method

    def __repr__(self):
        return (f"StabilityDecision({self.stable.size} points, "
                f"{int(np.count_nonzero(self.stable))} stable, "
                f"{self.n_undecided} undecided -> eigenvalues)")


def _eig_stable(task, user, timing, flat, pos):
    """``rho < 1`` by eigenvalues of the closed-loop matrices at ``pos``."""
    from symbolic.plants import plant_arrays

    out = np.empty(pos.size, dtype=bool)
    for s in range(0, pos.size, 2048):
        p = pos[s:s + 2048]
        sub = {k: (v if v.ndim == 0 else v[p]) for k, v in flat.items()}
        A = np.asarray(plant_arrays(task, user, kind="closed", **timing, **sub).A)
        A = A.reshape(-1, *A.shape[-2:])
        rho = (np.zeros(A.shape[0]) if A.shape[-1] == 0
               else np.abs(np.linalg.eigvals(A)).max(axis=-1))
        out[s:s + 2048] = np.broadcast_to(rho < 1.0, (p.size,))
    return out


def decide_stability(task, user, **params):
    """Certified stability of the linearised closed loop at many points.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    **params
        Keywords of :func:`symbolic.closed_loop`, missing ones from
        :func:`models.params.paper_design`; the continuous ones may be
        arrays that broadcast together, the timing, arm and controller ones
        are scalars (one model structure).

    Returns
    -------
    StabilityDecision
        Flat arrays over the broadcast points (C order).

    Notes
    -----
    Each point's characteristic polynomial (the closed form of
    :func:`symbolic.plants._structure_coefficients`, with its coefficients'
    rounding bound) is decided by the certified count of its zeros inside
    the unit circle (:func:`_unit_circle_count`): stable when all are
    inside, unstable when the count is proved smaller (a zero outside, none
    on the circle).  The rounding bound covers the per-tick gains' ``T a``,
    ``T h`` and the built-in cone's rotation factors' own rounding
    (:func:`symbolic.plant_inputs._rotation_error`), so the certificate
    holds for the parameters as given; a fixture's rotation factors
    (quadrature) are taken as computed.  Points it does not decide
    (a root within rounding of the circle), and every point of a model
    without a closed form (the controller elements, ``beta_e != 0``), take
    the eigenvalues of their closed-loop matrices, counted in
    ``n_undecided``.

    Examples
    --------
    >>> import numpy as np
    >>> d = decide_stability("path", "human", k_d=np.array([0.08, 0.3]))
    >>> d.stable.tolist(), d.n_undecided
    ([True, False], 0)
    """
    from models._checks import broadcast_shapes_named, real_array

    from .spectral import _resolve
    from models.params import ARM_KEYWORDS, CONTROLLER_KEYWORDS
    from .spectral import _TIMING

    p = _resolve(task, user, params)
    scal = _TIMING + ARM_KEYWORDS + CONTROLLER_KEYWORDS
    cont = {k: real_array(v, k) for k, v in p.items() if k not in scal}
    timing = {k: p[k] for k in scal if k in p}
    shape = broadcast_shapes_named(**{k: v.shape for k, v in cont.items()})
    size = int(np.prod(shape))
    flat = {k: (v if v.ndim == 0 else np.broadcast_to(v, shape).reshape(-1))
            for k, v in cont.items()}
    stable = np.zeros(size, dtype=bool)
    ok = np.zeros(size, dtype=bool)
    how = ("certified count of the zeros inside the unit circle (argument "
           "principle on FFT samples with Lipschitz and rounding bounds) of the "
           "closed-form characteristic polynomial")
    if size:
        from symbolic.plants import _structure_coefficients

        try:
            co, rel = _structure_coefficients(task, user, **timing, **flat, bound=True)
        except ValueError as exc:
            if "method='structure'" not in str(exc):
                raise
            co = None
            how = f"no closed form ({exc}): eigenvalues, NOT certified"
        if co is not None:
            co = np.broadcast_to(co, (size, co.shape[-1]))
            rel = np.broadcast_to(rel, co.shape)
            nd = co.shape[-1] - 1
            if nd == 0:
                stable[:], ok[:] = True, True
            else:
                with np.errstate(invalid="ignore"):
                    dev = rel * np.abs(co)
                dev = np.where(np.isfinite(dev), dev, np.inf)
                a = np.ascontiguousarray(co[:, ::-1])
                stable, ok = _decide_points(a, np.ascontiguousarray(dev[:, ::-1]), nd)
    if not ok.all():
        pos = np.flatnonzero(~ok)
        stable[pos] = _eig_stable(task, user, timing, flat, pos)
    dec = StabilityDecision(stable, ok, how)
    dec.method = (f"{how}; {dec.n_undecided} of {size} points undecided by it, "
                  f"by eigenvalues of the closed-loop matrices (rho < 1), NOT certified")
    return dec
