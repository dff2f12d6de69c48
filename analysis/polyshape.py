r"""The delay ring's shape certificate: the spectral radius of ``z^e T(z) + b`` from one or two roots, no count.

For the cells of :func:`analysis.polynodes._ring_stage` (a long delay line
``p(z) = z^e T(z) + b``, ``T`` real monic of degree ``dT`` in ``{1, 2}``,
``b`` real and nonzero, whose dominant roots lie on the delay ring): the
spectral radius from the polished ring roots next to the ring's widest
direction, certified by the shape of the ring instead of a circle count
(:func:`analysis.polycluster._count_inside`).  Let ``f = z^e T`` (so that
the roots of ``p`` are the points where ``f = -b``), ``w(z) = z f'(z) / f(z)
= e + sum_i z / (z - rho_i)`` (``rho_i`` the roots of ``T``) and
``N_i = {z : Re z / (z - rho_i) <= -e / dT}``, the closed disc of centre
``rho_i (1 - 1 / (2 K))`` and radius ``|rho_i| / (2 K)``, ``K = e / dT + 1``
(the image of the half-plane ``Re v <= -K`` under ``v -> rho_i (1 + 1 / v)``).

**Theorem.**  Suppose ``|f| < |b|`` on every ``N_i``.

1. *(The ring is a star-shaped curve.)*  Every ray ``{r e^{i theta}, r >
   0}`` meets the level set ``|f| = |b|`` exactly once, at ``r = rho(theta)``;
   ``rho`` is smooth and even, every root of ``p`` lies on ``Gamma = {rho(theta)
   e^{i theta}}``, and ``chi = arg f`` increases strictly along ``Gamma``, by
   ``2 pi`` from one root to the next.
   *Proof.*  Off the ``N_i`` every term ``Re z / (z - rho_i)`` exceeds ``-e /
   dT``, so ``Re w > 0``.  On a ray, ``phi(r) = log |f(r e^{i theta})|``
   has ``r phi'(r) = Re w``; ``phi -> -inf`` as ``r -> 0`` and ``phi -> inf``.
   A point with ``phi = log |b|`` is not in any ``N_i`` (where ``|f| <
   |b|``), so ``phi' > 0`` there: every crossing of the level is upward,
   hence there is exactly one.  The implicit function theorem (``d phi /
   d r > 0`` on ``Gamma``) makes ``rho`` smooth; ``rho(-theta) =
   rho(theta)`` (real coefficients).  Along ``Gamma``, ``log |f|`` is
   constant, so ``rho' / rho = Im w / Re w`` and ``d chi / d theta = |w|^2 /
   Re w > 0``; the roots are the points of ``Gamma`` where ``chi = arg(-b)
   mod 2 pi``.
   *Smaller discs* (``dT = 2``, what the code tests): with ``N_i(alpha) =
   {Re z / (z - rho_i) <= -alpha}`` (``K = alpha + 1``), the set ``Re w <=
   0`` lies in ``N_0(alpha_0) u N_1(alpha_1)``, ``alpha_i = e + beta_i``,
   ``beta_i >= -e / 2`` a lower bound of ``Re z / (z - rho_j)`` on ``U_i =
   N_i(e / 2)`` (:func:`_other_term`): a point with ``Re w <= 0`` has a
   term ``<= -e / 2``, so it lies in that ``U_i``, where its term is ``<= -e
   - beta_i``.  The proof above holds with these discs (``Re w > 0`` off
   them); the code tests ``alpha_i = e / 2`` first and ``e + beta_i`` on
   the rows where that fails.
2. *(The shape.)*  ``dT = 2``, ``t_2 > 0``: at radius ``r``, ``|T(r e^{i
   theta})|^2 = Q_r(cos theta)``, a quadratic of leading coefficient ``4 t_2
   r^2 > 0`` and vertex ``x^*(r) = -t_1 (r^2 + t_2) / (4 t_2 r)``.  On ``(0,
   pi)``, ``rho'`` has the sign of ``h(theta) = cos theta - x^*(rho(theta))``,
   and ``h`` changes sign at most once, from + to -.
   *Proof.*  ``rho' = Q'_rho(cos theta) sin theta / (2 Q phi_r)`` with
   ``phi_r > 0`` and ``Q'_r(x) = 8 t_2 r^2 (x - x^*(r))``.  At a zero of
   ``h``, ``rho' = 0``, so ``h' = -sin theta < 0``: every zero in ``(0,
   pi)`` is a strict downward crossing, and a - to + change would need an
   upward one.  ``dT = 1``: ``Q_r(x) = r^2 + t_1^2 + 2 t_1 r x``, so
   ``rho'`` has the sign of ``t_1`` on ``(0, pi)``.
3. *(The certificate.)*  Let ``w_a``, ``w_b`` be roots of ``p`` with ``0 <=
   theta_a < theta_b < theta_a + pi`` and no root of ``p`` on ``Gamma``
   strictly between them (case I), or ``w_a = conj(w_b)``, ``0 < theta_b <
   pi / 2`` and no root strictly between (case II, through ``theta = 0``).
   If ``h(theta_b) < 0`` (``dT = 1``: ``t_1 < 0``) and, in case I,
   ``h(theta_a) > 0``, then the spectral radius of ``p`` is ``max(|w_a|,
   |w_b|)``.
   *Proof.*  By 2, ``h < 0`` on ``[theta_b, pi)`` and, in case I, ``h > 0``
   on ``(0, theta_a]``: ``rho`` is non-increasing on ``[theta_b, pi]`` and
   non-decreasing on ``[0, theta_a]``.  By 1 every root is on ``Gamma``; a
   root in the upper half plane has ``theta <= theta_a`` (case I) or
   ``theta >= theta_b``, so its modulus is at most ``rho(theta_a)`` or
   ``rho(theta_b)``; the lower half holds the conjugates.

**No root between** (in 3).  ``chi(theta_b) - chi(theta_a)`` is a positive
multiple of ``2 pi`` (both are roots; ``chi`` increases); it is ``2 pi``, so
that no root lies between, when it is below ``4 pi``.  With ``arg f = e arg
z + sum_i arg(z - rho_i)`` it is ``e (theta_b - theta_a) + sum_i (A_i + 2
pi n_i)``: ``A_i = Arg((w_b - rho_i) / (w_a - rho_i))`` the change of
``arg(z - rho_i)`` along the chord ``[w_a, w_b]``, and ``n_i`` the winding
number about ``rho_i`` of the loop ``Gamma`` from ``w_a`` to ``w_b``, then
the chord back.  The loop lies in the sector ``theta_a <= arg z <= theta_b``
(narrower than ``pi``: both arcs are radial graphs over it), each ``rho_i``
lies strictly inside ``Gamma`` (``|f(rho_i)| = 0 < |b|``), so ``n_i = 1``
when ``rho_i`` is in the open sector beyond the chord (between the chord and
``Gamma``: the loop turns counter-clockwise about it) and ``0`` when it is
outside the sector or on the origin's side of the chord.

**The allowances.**  Everything holds for every polynomial of the
coefficients' rounding box (``dev_j = gamma |c_j|``, ``gamma = 10 (nd + 1)
eps + crel``): each member is again of this form; its roots of ``T`` lie in
the discs ``delta_i`` of :func:`analysis.polyring._box_top_discs`, its roots
``w`` in the Newton inclusion discs ``eps`` of the polished iterates (which
hold a root of every member, :func:`analysis.polycluster._polish`), its
``|b|`` is at least ``|b| (1 - gamma)``.  The bound of ``|f|`` on ``N_i``:
its largest value is on the boundary circle (maximum modulus), ``z = rho_i
(1 + v)`` with ``|v + 1 / (2 K)| = 1 / (2 K)``, where ``|z|^e |z - rho_i| =
|rho_i|^{e + 1} |1 + v|^e |v| <= |rho_i|^{e + 1} M`` (:func:`_n_max`) and
``|z - rho_j| <= |rho_i - rho_j| + |rho_i| / K``; so ``|f| <= |rho_i|^{e +
1} M (|rho_i - rho_j| + |rho_i| / K)`` (``dT = 1``: ``|rho|^{e + 1} M``),
with the discs' radii added to ``|rho_i|`` and ``|rho_i - rho_j|``.  ``h``: ``cos arg w`` within ``eps / (|z| - eps)`` of
``Re z / |z|``, ``x^*`` over the box of ``t_1``, ``t_2`` and ``|w|`` in
``|z| +- eps`` as an interval.  The chord tests (sector: ``Im conj(w_a)
rho_i``, ``Im conj(rho_i) w_b``; side: ``Im conj(w_b - w_a) (rho_i - w_a)``)
within the first-order bound of the discs' radii; ``arg`` moves by at most
``r / (|z - rho_i| - r)`` for centres moved by ``r``, and ``A_i`` is taken
only where ``|A_i|`` plus that stays below ``pi`` (no wrap of the principal
value).  Each test has a rounding term on top (``1e-12`` relative, or
``16 u`` of the products).  A row any test does not pass is not accepted;
nothing else is concluded from it (``ok`` False: the circle count decides).

Accepted when the discs used have ``2 eps <= 1e-9 max(1, rho)`` (the other
routes' tolerance); the radius is ``max |z|`` of the discs used.

References: P. Henrici, Applied and Computational Complex Analysis I
(1974) (the argument principle; inclusion discs).
"""

from __future__ import annotations

import numpy as np

from . import polyprofile as _prof
from .polydelay import _parts, _rpow, _top_coefficients, _top_roots, ring_split
from .polystab import _RHO_TOL, _U, _take_cols

__all__ = ["shape_radius", "shape_starts"]

#: Relative rounding allowance of the closed-form tests (their few products,
#: quotients and square roots, each below ``(e + 16) u`` with the power).
_SLACK = 1e-12


def _n_max(e, K):
    """``max |1 + v|^e |v|`` over the circle ``|v + 1 / (2 K)| = 1 / (2 K)``
    (the boundary of ``N_i`` in ``z = rho_i (1 + v)``; ``K >= 1``), with
    rounding room: there ``|1 + v|^2 = 1 - (2 K - 1) |v|^2``, ``|v| = t`` in
    ``[0, 1 / K]``, and ``(1 - (2 K - 1) t^2)^{e / 2} t`` is largest at ``t^2
    = 1 / ((2 K - 1) (e + 1))``, inside the range for ``K <= e + 1 + sqrt(e
    (e + 1))`` (inf above: not used)."""
    K = np.asarray(K, dtype=float)
    out = (e / (e + 1.0)) ** (0.5 * e) / np.sqrt((2.0 * K - 1.0) * (e + 1.0)) * (1.0 + 1e-12)
    return np.where((K >= 1.0) & (K <= e + 1.0 + np.sqrt(e * (e + 1.0))), out, np.inf)


def _other_term(ri, di, rj, dj, e):
    r"""A lower bound ``beta`` (clipped to ``[-e / 2, 1]``) of ``Re z / (z -
    rho_j)`` on ``U_i = N_i(e / 2)`` (the disc of centre ``C = rho_i (1 - 1 /
    (2 K))``, radius ``s = |rho_i| / (2 K)``, ``K = e / 2 + 1``), every
    ``rho_i`` in the disc ``(ri, di)`` and ``rho_j`` in ``(rj, dj)``: where
    ``Re w <= 0`` in ``U_i``, ``Re z / (z - rho_i) <= -e - beta``, so the bad
    set ``Re w <= 0`` lies in ``N_i(e + beta)`` there (module docstring).
    On a disc ``D(C, s)`` not holding ``rho``, ``1 / (z - rho)`` ranges over
    the disc of centre ``conj(D) / (|D|^2 - s^2)`` and radius ``s / (|D|^2 -
    s^2)`` (``D = C - rho``), so ``Re rho / (z - rho) >= (Re(rho conj D) -
    |rho| s) / (|D|^2 - s^2)``; the member's ``U_i`` lies in ``D(C, s +
    di)``, its ``rho_j`` within ``dj``, which moves ``rho / (z - rho)`` by at
    most ``dj |z| / (|z - rj| - dj)^2``."""
    K = 0.5 * e + 1.0
    C = ri * (1.0 - 0.5 / K)
    s = np.abs(ri) / (2.0 * K) + di
    D = C - rj
    aD = np.abs(D)
    den = aD * aD - s * s
    lo = (rj.real * D.real + rj.imag * D.imag - np.abs(rj) * s) / den
    near = aD - s - dj
    lo = lo - dj * (np.abs(C) + s) / (near * near) - 1e-12 * (1.0 + np.abs(lo))
    beta = 1.0 + lo
    beta = np.where((aD > s) & (near > 0) & np.isfinite(beta), beta, -0.5 * e)
    return np.clip(beta, -0.5 * e, 1.0)


def _arg_move(r, dist):
    """Bound of the change of ``arg(z - c)`` when ``z - c`` moves by at most
    ``r`` from a point at distance ``dist`` (``arcsin(x) <= x / (1 - x)``;
    inf where ``r >= dist / 2``)."""
    x = r / dist
    return np.where(x < 0.5, x / (1.0 - x), np.inf)


def _h_signs(z, ez, t1, t2, d1, d2, dT, which=None):
    """``(neg, pos)``: ``h < 0`` (``> 0``) at every root in the discs ``(z,
    ez)`` of every member of the box (module docstring, Theorem 2); for
    ``dT = 1`` ``neg`` is ``t_1 < 0`` on the box and ``pos`` False.  With
    ``which`` 0 (1) only ``neg`` (``pos``) is computed, the other is None."""
    if dT == 1:
        neg = np.broadcast_to((t1 + d1 < 0)[:, None], z.shape)
        return neg, np.zeros(z.shape, dtype=bool)
    az = np.abs(z)
    c = z.real / az
    dc = _arg_move(ez, az) + 4.0 * _U
    rlo, rhi = az - ez, az + ez
    t2lo, t2hi = (t2 - d2)[:, None], (t2 + d2)[:, None]
    # S = r / t2 + 1 / r > 0 as an interval; x* = -(t1 / 4) S
    s_hi = (rhi / t2lo + 1.0 / rlo) * (1.0 + _SLACK)
    s_lo = (rlo / t2hi + 1.0 / rhi) * (1.0 - _SLACK)
    ta, tb = -(t1 - d1)[:, None] * 0.25, -(t1 + d1)[:, None] * 0.25
    corners = (ta * s_lo, ta * s_hi, tb * s_lo, tb * s_hi)
    ok = (rlo > 0) & (t2lo > 0)
    neg = pos = None
    if which != 1:
        xlo = np.minimum(np.minimum(corners[0], corners[1]), np.minimum(corners[2], corners[3]))
        xlo = xlo - _SLACK * np.abs(xlo)
        neg = ok & (c + dc < xlo)
    if which != 0:
        xhi = np.maximum(np.maximum(corners[0], corners[1]), np.maximum(corners[2], corners[3]))
        xhi = xhi + _SLACK * np.abs(xhi)
        pos = ok & (c - dc > xhi)
    return neg, pos


def _no_root_between(za, ea, zb, eb, r, d, e):
    r"""Whether ``chi`` changes by exactly ``2 pi`` from the root in the disc
    ``(za, ea)`` to the one in ``(zb, eb)`` along the ring (module
    docstring), for every member: the sector ``arg za < arg z < arg zb`` is
    narrower than ``pi``, the winding number about each root of ``T`` (discs
    ``(r, d)``) is decided, and ``e (theta_b - theta_a) + sum (A_i + 2 pi
    n_i)`` with its allowance lies in ``(0, 4 pi)``."""
    # (every expression written as in-place updates of fresh temporaries,
    # in its order of operations: the same values)
    zar, zai, zbr, zbi = za.real, za.imag, zb.real, zb.imag
    aza, azb = np.abs(za), np.abs(zb)
    # the sector: Im conj(za) zb = |za| |zb| sin(theta_b - theta_a) > 0
    cross = zar * zbi
    t = zai * zbr
    cross -= t
    mc = ea * azb  # (ea azb + eb aza + ea eb) + 8 u aza azb
    np.multiply(eb, aza, out=t)
    mc += t
    np.multiply(ea, eb, out=t)
    mc += t
    w = aza * (8.0 * _U)
    w *= azb
    mc += w
    ok = cross > mc
    dot = zar * zbr
    np.multiply(zai, zbi, out=t)
    dot += t
    tot = np.arctan2(cross, dot)  # theta_b - theta_a in (0, pi)
    tot *= e  # e dth
    allow = _arg_move(ea, aza)
    allow += _arg_move(eb, azb)
    allow *= e
    allow += 1e-12 * (e * np.pi + 10.0)
    D = zb - za
    Dr, Di = D.real, D.imag
    aD = np.abs(D)
    eab = ea + eb
    for i in range(r.shape[1]):
        ri, di = r[:, i], d[:, i]
        rr, rim = ri.real, ri.imag
        ari = np.abs(ri)
        # in the open sector: Im conj(za) ri > 0 and Im conj(ri) zb > 0
        sa = zar * rim
        np.multiply(zai, rr, out=t)
        sa -= t
        sb = rr * zbi
        np.multiply(rim, zbr, out=t)
        sb -= t
        # ma = ea (ari + di) + aza di + ea di + 8 u aza ari (mb with eb, azb)
        ad = ari + di
        ma = ea * ad
        np.multiply(aza, di, out=t)
        ma += t
        np.multiply(ea, di, out=t)
        ma += t
        np.multiply(aza, 8.0 * _U, out=w)
        w *= ari
        ma += w
        mb = eb * ad
        np.multiply(azb, di, out=t)
        mb += t
        np.multiply(eb, di, out=t)
        mb += t
        np.multiply(azb, 8.0 * _U, out=w)
        w *= ari
        mb += w
        inside = sa > ma
        inside &= sb > mb
        np.negative(ma, out=ma)
        np.negative(mb, out=mb)
        outside = sa < ma
        outside |= sb < mb
        # the side of the chord: Im conj(zb - za) (ri - za) > 0 on the origin's
        E = ri - za
        Er, Ei = E.real, E.imag
        aE = np.abs(E)
        s = Dr * Ei
        np.multiply(Di, Er, out=t)
        s -= t
        # ms = eab aE + aD (di + ea) + eab (di + ea) + 16 u aD aE
        de = di + ea
        ms = eab * aE
        np.multiply(aD, de, out=t)
        ms += t
        np.multiply(eab, de, out=t)
        ms += t
        np.multiply(aD, 16.0 * _U, out=w)
        w *= aE
        ms += w
        np.negative(ms, out=t)
        beyond = s < t
        beyond &= inside
        near = s > ms
        near &= inside
        outside |= beyond
        outside |= near
        ok &= outside
        # A_i: the chord's angle seen from rho_i, no wrap within its allowance
        Fb = zb - ri  # A = Arg((zb - ri) / (za - ri)) = arg(Fb conj(-E))
        Fr, Fi = Fb.real, Fb.imag
        y = Fr * Ei
        np.multiply(Fi, Er, out=t)
        y -= t
        x = Fr * Er
        np.multiply(Fi, Ei, out=t)
        x += t
        np.negative(x, out=x)
        A = np.arctan2(y, x)
        np.add(ea, di, out=de)
        mv = _arg_move(de, aE)
        np.add(eb, di, out=de)
        mv += _arg_move(de, np.abs(Fb))
        np.abs(A, out=t)
        t += mv
        t += 1e-12
        ok &= t < np.pi
        tot += A
        tot += np.where(beyond, 2.0 * np.pi, 0.0)
        allow += mv
    ok &= (tot - allow > 0) & (tot + allow < 4.0 * np.pi) & np.isfinite(tot + allow)
    return ok


#: Newton steps on ``log z`` of :func:`shape_starts` on each branch.
_START_STEPS = 3


#: Newton steps on ``log r`` of :func:`shape_starts` along the widest
#: direction, before the branch index is read there (next to a real root of
#: ``T`` the estimate of :func:`analysis.polyring._widest_cos` may lie on its
#: other side, where ``arg T`` is off by ``pi``).
_RADIUS_STEPS = 3


def _start_setup(cv, exps, nd):
    """The per-row data of :func:`shape_starts`: ``T``'s coefficients, the
    widest direction ``theta^*`` (``cos``, ``sin``) with the ring's radius
    there and its log (Newton on ``log r``, carried: no ``log`` of ``r``),
    the nearest branch's offset ``off / e`` from
    it and the side ``k2`` of the other; None where the structure does not
    apply."""
    from .polyring import _widest_cos

    m = cv.shape[0]
    split = ring_split(exps, nd)
    if split is None or m == 0 or split[2] > 2:
        return None
    i, e, dT = split
    tc = _top_coefficients(cv, exps, nd, i, dT)
    b = cv[:, -1]
    with np.errstate(all="ignore"):
        lb2 = np.log(b * b)
        c, r, lr = _widest_cos(tc, dT, lb2, e, with_log=True)
        sn = np.sqrt(np.maximum(1.0 - c * c, 0.0))
        ts = np.arctan2(sn, c)
        t1 = tc[:, 1]
        t2 = tc[:, 2] if dT == 2 else 0.0
        for k in range(_RADIUS_STEPS + 1):  # Newton on log r along theta*
            # (in-place updates of fresh temporaries: the same operations and
            # values; the last pass needs T only, not z T')
            x, y = r * c, r * sn
            last = k == _RADIUS_STEPS
            Tr, Ti, Dr, Di = _top_values(x, y, t1, t2, dT, derivative=not last)
            if last:
                break
            T2 = Tr * Tr
            T2 += Ti * Ti
            g = np.log(T2)
            g -= lb2
            g *= 0.5
            g += e * lr  # e lr + 0.5 (log T2 - lb2)  (log r carried: no log(r))
            wr = Dr * Tr
            wr += Di * Ti
            wr /= T2
            wr += e  # Re w = e + Re z T' / T
            np.copyto(wr, float(e), where=~(wr > 0.25 * e))
            g /= wr
            lr = lr - g
            r = np.exp(lr)
        argb = np.where(b < 0, np.pi, 0.0)
        chi = e * ts + np.arctan2(Ti, Tr) - argb
        off = np.pi - (chi - (2.0 * np.pi) * np.floor(chi / (2.0 * np.pi)))
        # the other side of theta*: below when the nearest branch is above
        k2 = np.where((off > 0) & (c < 1.0), -1.0, 1.0)
        k2 = np.where(c <= -1.0, -1.0, k2)
    if _prof._REC is not None:
        _prof.work("r", m * (60 + 30 * _RADIUS_STEPS), 60 + 30 * _RADIUS_STEPS)
        _prof.work("f", m * (8 + 3 * _RADIUS_STEPS), 8 + 3 * _RADIUS_STEPS)
        _prof.work("a", m * 2, 2)
    return dict(e=e, dT=dT, tc=tc, lb2=lb2, amb=np.pi - argb, c=c, sn=sn, ts=ts,
                r=r, lr=lr, off=off / e, k2=k2)


def _top_values(x, y, t1, t2, dT, derivative=True):
    """``(Re T, Im T, Re z T', Im z T')`` of the top part ``T(z) = z^2 + t1 z
    + t2`` (``dT = 2``) or ``z + t1`` (``dT = 1``) at ``z = x + i y``, in
    real arithmetic, written as in-place updates of fresh temporaries (the
    same operations and values as the expressions in the comments); without
    ``derivative`` the last two are None for ``dT = 2``."""
    if dT != 2:
        return x + t1, y, x, y
    h = x * 2.0
    h += t1  # 2 x + t1
    Tr = x + t1
    Tr *= x
    Tr -= y * y
    Tr += t2  # (x + t1) x - y y + t2
    Ti = h * y  # (2 x + t1) y
    if not derivative:
        return Tr, Ti, None, None
    Dr = h * x
    h = y * 2.0
    h *= y
    Dr -= h  # (2 x + t1) x - (2 y) y
    Di = x * 4.0
    Di += t1
    Di *= y  # (4 x + t1) y
    return Tr, Ti, Dr, Di


def _branch(S, rows, k, steps=_START_STEPS):
    r"""Newton on ``log z`` (:func:`shape_starts`) on the branch ``k`` (an
    array of 0, -1, +1: branches from the nearest one to ``theta^*``) of the
    rows ``rows`` of the setup ``S`` (None: all of them); ``Im >= 0`` (nan
    where not finite).
    ``e^{i angle}`` by the addition theorem from ``theta^*``'s (no cos / sin
    of the branch angles) and turned by each step's change."""
    from .polyring import _cis_small

    e, dT = S["e"], S["dT"]
    w = 2.0 * np.pi / e
    with np.errstate(all="ignore"):
        if rows is None:  # every row of the setup (the arrays themselves)
            c, sn, off, lb2, amb, ts = (S[n] for n in ("c", "sn", "off", "lb2", "amb", "ts"))
            t1 = S["tc"][:, 1].copy()
            t2 = S["tc"][:, 2].copy() if dT == 2 else 0.0
            lr, rb = S["lr"], S["r"]
        else:
            c, sn, off = S["c"][rows], S["sn"][rows], S["off"][rows]
            t1 = S["tc"][rows, 1]
            t2 = S["tc"][rows, 2] if dT == 2 else 0.0
            lb2, amb, ts = S["lb2"][rows], S["amb"][rows], S["ts"][rows]
            lr, rb = S["lr"][rows], S["r"][rows]
        n = c.shape[0]
        k = np.broadcast_to(k, (n,))
        tb = ts + off + w * k
        co, so = _cis_small(off)
        ck, sk = np.cos(w), np.sin(w) * k  # k in {-1, 0, 1}
        ck = np.where(k == 0, 1.0, ck)
        ca, sa = c * co - sn * so, sn * co + c * so
        ur, ui = ca * ck - sa * sk, sa * ck + ca * sk
        ang = tb.copy()
        for _ in range(steps):
            # (the expressions of each step written as in-place updates of
            # fresh temporaries: the same operations, the same values)
            x, y = rb * ur, rb * ui
            Tr, Ti, Dr, Di = _top_values(x, y, t1, t2, dT)
            T2 = Tr * Tr
            T2 += Ti * Ti
            an = np.arctan2(Ti, Tr)
            np.subtract(amb, an, out=an)
            an /= e  # (amb - atan2(Ti, Tr)) / e
            t = tb - an
            t /= w
            np.round(t, out=t)
            t *= w
            an += t  # on the branch: an + w round((tb - an) / w)
            gr = np.log(T2)
            np.subtract(lb2, gr, out=gr)
            gr /= 2.0 * e
            np.subtract(lr, gr, out=gr)  # G / e = lr - (lb2 - log T2) / (2 e)
            gi = ang - an
            ie = T2 * e
            np.divide(1.0, ie, out=ie)  # 1 / (e T2)
            qr = Dr * Tr
            qr += Di * Ti
            qr *= ie
            qr += 1.0  # w / e = 1 + (Dr Tr + Di Ti) ie
            qi = Di * Tr
            qi -= Dr * Ti
            qi *= ie
            qq = qr * qr
            qq += qi * qi
            cr = gr * qr
            cr += gi * qi
            cr /= qq
            ci = gi * qr
            ci -= gr * qi
            ci /= qq
            far = ~((qr > 0.25) & (qq < 16.0))  # next to T's roots: the fixed point
            np.copyto(cr, gr, where=far)
            np.copyto(ci, gi, where=far)
            cd, sd = _cis_small(-ci)
            nr = ur * cd
            nr -= ui * sd
            ni = ur * sd
            ni += ui * cd
            ur, ui = nr, ni
            ang -= ci
            lr = lr - cr
            rb = np.exp(lr)
        out = np.empty(n, dtype=complex)
        out.real = rb * ur
        out.imag = np.abs(rb * ui)
        out[~np.isfinite(out)] = np.nan
    if _prof._REC is not None:  # per step: T, z T', atan2, log, exp, the
        # division by w / e and the turn (_cis_small: 30 products)
        _prof.work("r", n * (75 * steps + 40), 75 * steps + 40)
        _prof.work("f", n * 2 * steps + n, 2 * steps + 1)
        _prof.work("a", n * steps, steps)
    return out


def shape_starts(cv, exps, nd, steps=_START_STEPS):
    r"""Two warm starts (m, 2) on the delay ring of ``p = z^e T(z) + b``
    (``deg T <= 2``, ``Im >= 0``): the branch of ``z^e = -b / T(z)`` nearest
    the ring's widest direction ``theta^*`` (:func:`analysis.polyring._widest_cos`,
    then ``_RADIUS_STEPS`` Newton steps on ``log r`` along it) and the next one on the
    other side of ``theta^*`` (the one above when ``theta^* = 0``), each by
    ``steps`` Newton steps on ``G(u) = e u + log T(e^u) - log(-b) - 2 pi i
    k`` in ``u = log z`` from ``theta^*``'s radius (``G' = w = e + z T' /
    T``; the fixed point ``u - G / e`` of
    :func:`analysis.polyring.ring_pair_starts` where ``w / e`` is far from 1,
    next to a root of ``T``).  Warm starts only: nothing is concluded from
    them (nan where the structure does not apply).  :func:`shape_radius`
    computes the second column only on the rows the first leaves."""
    m = cv.shape[0]
    out = np.full((m, 2), np.nan + 0j)
    S = _start_setup(cv, exps, nd)
    if S is None:
        return out
    rows = np.arange(m)
    out[:, 0] = _branch(S, rows, 0.0, steps)
    out[:, 1] = _branch(S, rows, S["k2"], steps)
    return out


def _prepare(cv, exps, nd, crel):
    """The per-row parts of the certificate that do not depend on the
    candidate roots (module docstring): ``T``'s roots and their box discs,
    the test ``|f| < |b|`` on every ``N_i`` (``good``, with ``t_2 > 0`` on the
    box for ``dT = 2``, ``t_1 < 0`` for ``dT = 1``), and the box of ``t_1``,
    ``t_2``; None where the structure does not apply."""
    split = ring_split(exps, nd)
    if split is None or cv.shape[0] == 0 or split[2] > 2:
        return None
    from .polyring import _box_top_discs

    _, e, dT = split
    m = cv.shape[0]
    tc, tdev = _parts(cv, exps, nd, crel, split)[:2]
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    b = cv[:, -1]
    with np.errstate(all="ignore"):
        r = _top_roots(tc, dT, columns=True)
        d, okd = _box_top_discs(tc, tdev, dT, r)
        A = np.abs(r) + d
        bmin = np.abs(b) * (1.0 - g) * (1.0 - _SLACK)
        good = okd & (b != 0) & np.isfinite(bmin)
        if dT == 2:
            # first alpha_i = e / 2 (K = e / 2 + 1, every row); on the rows it
            # does not pass, alpha_i = e + beta_i (_other_term: K >= e / 2 + 1,
            # so the bound only falls)
            sep = np.abs(r[:, 0] - r[:, 1]) + d[:, 0] + d[:, 1]
            Ae = [_rpow(A[:, i], e + 1) for i in range(2)]
            K0 = 0.5 * e + 1.0
            M0 = _n_max(e, K0)
            fine = [Ae[i] * M0 * (sep + A[:, i] / K0) * (1.0 + _SLACK) < bmin
                    for i in range(2)]
            for i in range(2):
                j = np.flatnonzero(good & ~fine[i])
                if j.size:
                    K = e + 1.0 + _other_term(r[j, i], d[j, i], r[j, 1 - i], d[j, 1 - i], e)
                    fine[i][j] = (Ae[i][j] * _n_max(e, K) * (sep[j] + A[j, i] / K)
                                  * (1.0 + _SLACK) < bmin[j])
            good &= fine[0] & fine[1]
        else:
            good &= _rpow(A[:, 0], e + 1) * _n_max(e, e + 1.0) * (1.0 + _SLACK) < bmin
        t1, d1 = tc[:, 1], tdev[:, 1]
        if dT == 2:
            t2, d2 = tc[:, 2], tdev[:, 2]
            good &= t2 - d2 > 0
        else:  # (t_1 < 0 on the box: _h_signs)
            t2 = d2 = np.zeros(m)
    if _prof._REC is not None:
        _prof.work("r", m * 90, 90)
        _prof.work("f", m * 6, 6)
    return dict(e=e, dT=dT, r=r, d=d, good=good, t1=t1, t2=t2, d1=d1, d2=d2)


def _fine(z, ez, tol):
    """Discs accepted (``2 eps <= tol max(1, |z|)``) and off the real axis."""
    return (np.isfinite(ez) & (2.0 * ez <= tol * np.maximum(1.0, np.abs(z)))
            & (z.imag > ez * (1.0 + 1e-12)))


def _case_two(P, rows, z, ez, tol):
    """Rows (of ``rows``) certified by case II (module docstring, Theorem 3)
    with the root in the disc ``(z, ez)`` (1-d, one per row of ``rows``)."""
    with np.errstate(all="ignore"):
        c = (P["good"][rows] & _fine(z, ez, tol) & (z.real > ez)
             & _h_signs(z[:, None], ez[:, None], P["t1"][rows], P["t2"][rows], P["d1"][rows],
                        P["d2"][rows], P["dT"], which=0)[0][:, 0])
        ix = np.flatnonzero(c)
        if ix.size:
            nb = _no_root_between(z[ix].conj(), ez[ix], z[ix], ez[ix],
                                  _take_cols(P["r"], rows[ix]), _take_cols(P["d"], rows[ix]),
                                  P["e"])
            c[ix[~nb]] = False
    if _prof._REC is not None:
        _prof.work("r", rows.size * 140, 140)
        _prof.work("a", rows.size * 4, 4)
    return c


def _case_one(P, rows, za, ea, zb, eb, tol):
    """Rows (of ``rows``) certified by case I with the roots in the discs
    ``(za, ea)``, ``(zb, eb)`` (either order): ``(ok, zdom)``."""
    with np.errstate(all="ignore"):
        sw = (za.real * zb.imag - za.imag * zb.real) < 0  # zb first: exchange
        za, zb = np.where(sw, zb, za), np.where(sw, za, zb)
        ea, eb = np.where(sw, eb, ea), np.where(sw, ea, eb)
        t1, t2, d1, d2 = (P[k][rows] for k in ("t1", "t2", "d1", "d2"))
        neg_b = _h_signs(zb[:, None], eb[:, None], t1, t2, d1, d2, P["dT"], which=0)[0][:, 0]
        pos_a = _h_signs(za[:, None], ea[:, None], t1, t2, d1, d2, P["dT"], which=1)[1][:, 0]
        c = P["good"][rows] & _fine(za, ea, tol) & _fine(zb, eb, tol) & neg_b & pos_a
        ix = np.flatnonzero(c)
        if ix.size:
            nb = _no_root_between(za[ix], ea[ix], zb[ix], eb[ix],
                                  _take_cols(P["r"], rows[ix]), _take_cols(P["d"], rows[ix]),
                                  P["e"])
            c[ix[~nb]] = False
        zdom = np.where(np.abs(za) >= np.abs(zb), za, zb)
    if _prof._REC is not None:
        _prof.work("r", rows.size * 200, 200)
        _prof.work("a", rows.size * 4, 4)
    return c, zdom


def _by_columns(cv):
    """The coefficients ``cv`` (m, t) column by column: each column
    contiguous, and so ``T``'s coefficients, roots and discs that
    :func:`shape_radius` derives from them.  The kernels' column arithmetic
    then runs on contiguous operands (a sum of 21 490 real rows: 5.5 us
    against 23.0 us on a row-major array's strided column here; a modulus
    4.7 against 15.1 us).  Every kernel is elementwise on them: the same
    values either way (``tests/test_column_layout.py``)."""
    return np.asfortranarray(cv)


def shape_radius(cv, exps, nd, crel, tol=_RHO_TOL, starts=None):
    r"""Certified spectral radius of ``z^e T(z) + b`` (``deg T <= 2``) by the
    ring's shape (module docstring), from the two branches of
    :func:`shape_starts` polished by Newton
    (:func:`analysis.polycluster._polish`, with its inclusion discs): the
    first alone (case II) on every row, then both (case I) on the rows
    left.

    Parameters
    ----------
    cv : ndarray (m, t)
        Nonzero coefficients (monic) at descending ``exps``; ``t = dT + 2``
        (the top part and one constant tail coefficient).
    exps : ndarray of int (t,)
    nd : int
        Degree.
    crel : float
        Bound on the coefficients' relative error.
    tol : float
        Accepted when ``2 eps <= tol max(1, rho)`` for the discs used.
    starts : ndarray of complex (m, 2), optional
        The warm starts (when None, :func:`shape_starts`' columns, the second
        only on the rows the first leaves).

    Returns
    -------
    rho : ndarray (m,)
        The spectral radius (nan where not accepted).
    zdom : ndarray of complex (m,)
        The dominant root's iterate (``Im > 0``).
    ok : ndarray of bool (m,)
        Certified: ``|rho - rho_true| <= tol max(1, rho) / 2``.
    """
    from .polycluster import _polish

    m = cv.shape[0]
    rho = np.full(m, np.nan)
    zdom = np.full(m, np.nan + 0j)
    ok = np.zeros(m, dtype=bool)
    with _prof.stage("shape certificate", m):
        cv = _by_columns(cv)
        P = _prepare(cv, exps, nd, crel)
    if P is None:
        return rho, zdom, ok
    rows = np.flatnonzero(P["good"])
    if not rows.size:
        return rho, zdom, ok
    cg, sub = None, None  # the rows' coefficients; their rows in S (None: all)
    if starts is None:
        # the setup on the rows the certificate can accept only (row by row
        # the same values)
        with _prof.stage("shape starts", m):
            cg = _take_cols(cv, rows)
            S = _start_setup(cg, exps, nd)
            s0 = _branch(S, None, 0.0)
    else:
        s0 = starts[rows, 0]
    fin = np.isfinite(s0)
    if not fin.all():
        rows, s0 = rows[fin], s0[fin]
        sub, cg = np.flatnonzero(fin), None
    if not rows.size:
        return rho, zdom, ok
    # (starts on the ring: no lost-start test, analysis.polycluster._polish,
    # which changes no accepted disc.  Steps at most analysis.polycluster._STEPS
    # = 20: 12 left the README map and 160 random rcm/human maps bitwise
    # unchanged, but on 150 others (seed 42) moved 5 radii of one map (human
    # delay 60 ticks) by up to 9.2e-13 from their 50-digit values, to the
    # cluster certificate's; 20: 1.1e-16)
    with _prof.stage("shape polish", rows.size):
        z0, e0 = _polish(_take_cols(cv, rows) if cg is None else cg, exps, nd, crel,
                         s0[:, None].copy(), tol, lost=False)
    z0, e0 = z0[:, 0], e0[:, 0]
    with _prof.stage("shape certificate", rows.size):
        c2 = _case_two(P, rows, z0, e0, tol)
    sel = rows[c2]
    ok[sel], rho[sel], zdom[sel] = True, np.abs(z0[c2]), z0[c2]
    left = np.flatnonzero(~c2 & _fine(z0, e0, tol))
    if not left.size:
        return rho, zdom, ok
    rl = rows[left]
    if starts is None:
        with _prof.stage("shape starts", rl.size):
            ls = left if sub is None else sub[left]
            s1 = _branch(S, ls, S["k2"][ls])
    else:
        s1 = starts[rl, 1]
    with _prof.stage("shape polish", rl.size):
        z1, e1 = _polish(_take_cols(cv, rl), exps, nd, crel, s1[:, None].copy(), tol, lost=False)
    with _prof.stage("shape certificate", rl.size):
        c1, zd = _case_one(P, rl, z0[left], e0[left], z1[:, 0], e1[:, 0], tol)
    sel = rl[c1]
    ok[sel], rho[sel], zdom[sel] = True, np.abs(zd[c1]), zd[c1]
    return rho, zdom, ok
