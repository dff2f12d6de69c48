r"""Polynomial-stability kernels shared by the analyses.

Point-level, batched (numpy, many polynomials side by side) kernels on
real polynomials given by their nonzero coefficients (sparse: a few delay
taps):

* sparse Horner evaluation of ``p`` and ``p'`` (:func:`_p_and_dp`,
  :func:`_sparse_horner`) and of the rounding sums ``sum |c_k| x^k``;
* Schur-Cohn (Marden) counts of the zeros inside the unit circle, for
  single polynomials and certified over a box of polynomials in affine
  arithmetic with rounding bounds (:func:`_schur_cohn_point`,
  :func:`_schur_cohn_count`);
* certified Newton polishing of every root with disjoint inclusion discs
  (:func:`_certified_radius`), and the Newton inclusion disc of one root
  (:func:`_disc_bound`);
* exact roots by companion eigenvalues (:func:`_companion_roots`), the
  dominant root of a root set (:func:`_dominant_of_roots`).

The batched certified spectral radius of a family of polynomials (the
routes that use these kernels) is :mod:`analysis.polyradius`; the closed
loop's spectral radius over parameter arrays :mod:`analysis.spectral`.
References: M. Marden, Geometry of Polynomials, 2nd ed., 1966 (the
Schur-Cohn algorithm); the inclusion disc ``|w - z| <= n |p(z)/p'(z)|``
from ``p'/p = sum_i 1/(z - r_i)``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import polyprofile as _prof

__all__ = []

#: Newton iterations before a cell falls back to eigenvalues.
_NEWTON_MAX_ITER = 10

#: Absolute tolerance of the certified spectral radius (per unit of rho).
_RHO_TOL = 1e-9

#: Unit roundoff.
_U = np.finfo(float).eps / 2


def _companion_roots(cvals, cols, nd):
    """Roots of monic core polynomials by batched companion eigenvalues."""
    m = cvals.shape[0]
    C = np.zeros((m, nd, nd))
    C[:, 0, cols[1:] - 1] = -cvals[:, 1:]
    if nd > 1:
        i = np.arange(1, nd)
        C[:, i, i - 1] = 1.0
    if _prof._REC is None:
        return np.linalg.eigvals(C)
    c0 = time.process_time()  # LAPACK, not numpy elementwise: its measured time
    out = np.linalg.eigvals(C)
    _prof.work("s", time.process_time() - c0, 1)
    return out


def _rsum(x):
    """``x.sum(axis=1)`` of a narrow float array (m, k), k <= 8, column by
    column: numpy sums such rows in this order (the same values; checked
    in tests/test_polyarcs.py), without the cost of a reduction along a
    short axis."""
    if x.ndim != 2 or not 1 <= x.shape[1] <= 8 or x.dtype == bool:
        return x.sum(axis=1)
    out = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        out += x[:, j]
    return out


def _rprod(x):
    """``np.prod(x, axis=1)`` of a narrow float array, column by column (as
    :func:`_rsum`)."""
    if x.ndim != 2 or not 1 <= x.shape[1] <= 8 or x.dtype == bool:
        return np.prod(x, axis=1)
    out = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        out *= x[:, j]
    return out


def _take(x, idx):
    """``x[idx]`` on the first axis of ``x`` for an integer index array or a
    boolean mask ``idx``: the same elements by ``np.take`` / ``np.compress``
    (numpy's fancy indexing of a 2-D array copies element by element: 50-90
    us for 8192 rows of 4 columns here, against 5-8 us)."""
    idx = np.asarray(idx)
    if idx.dtype == bool:
        return np.compress(idx, x, axis=0)
    return np.take(x, idx, axis=0)


def _take_cols(x, idx):
    """``_take(x, idx)`` of a 2-D array whose columns are contiguous (a
    closed form's narrow coefficients, :class:`analysis.polyradius._Rows`,
    and their row slices) in the same layout: each column gathered on its
    own (``np.take`` of a row-major array copies a column-major one whole
    first).  The same elements; other arrays as :func:`_take`."""
    if x.ndim == 2 and x.shape[1] > 1 and x.strides[0] == x.itemsize:
        idx = np.asarray(idx)
        if idx.dtype == bool:
            return np.compress(idx, x.T, axis=1).T
        return np.take(x.T, idx, axis=1).T
    return _take(x, idx)


def _rall(x):
    """``np.all(x, axis=1)`` of a narrow boolean array, column by column."""
    if x.ndim != 2 or not 1 <= x.shape[1] <= 8 or x.dtype != bool:
        return np.all(x, axis=1)
    out = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        out &= x[:, j]
    return out


def _ipow(z, k, cache):
    """``z**k`` for an integer ``k >= 1`` by squaring (cached per call)."""
    if k in cache:
        return cache[k]
    if k == 1:
        out = z
    elif k % 2 == 0:
        h = _ipow(z, k // 2, cache)
        out = h * h
    else:
        out = _ipow(z, k - 1, cache) * z
    cache[k] = out
    return out


def _chain(k):
    """The squarings (True) and products by ``z`` (False) that form ``z**k``
    (``k >= 2``) from ``z`` in :func:`_ipow`'s order (cached)."""
    plan = _CHAINS.get(k)
    if plan is None:
        plan = []
        j = k
        while j > 1:
            plan.append(j % 2 == 0)
            j = j // 2 if j % 2 == 0 else j - 1
        plan = _CHAINS[k] = tuple(reversed(plan))
    return plan


_CHAINS = {}


def _gaps(exps):
    """The gaps ``exps[j - 1] - exps[j]`` (a tuple of ints) and whether at most
    one exceeds 1, cached per exponent sequence (its dtype and bytes): the
    kernels evaluate the same few structures thousands of times."""
    key = (exps.dtype.str, exps.tobytes()) if isinstance(exps, np.ndarray) else tuple(exps)
    got = _GAPS.get(key)
    if got is None:
        gaps = tuple(int(exps[j - 1] - exps[j]) for j in range(1, len(exps)))
        got = (gaps, sum(g > 1 for g in gaps) <= 1)
        if len(_GAPS) >= 4096:
            _GAPS.clear()
        _GAPS[key] = got
    return got


_GAPS = {}


def _p_and_dp(z, cvals, exps):
    """Sparse Horner evaluation of ``p(z)`` and ``p'(z)``.

    ``cvals`` (m, t) the nonzero coefficients (first = 1, monic) at
    descending exponents ``exps`` (last 0); ``z`` (m, k), or (m,) (one
    point per row).  Each ``a * b + c`` is formed as ``t = a * b; t += c``
    on the fresh product (one temporary instead of two; the same IEEE
    operations, so the same values, for real and complex arrays).
    """
    gaps, one_gap = _gaps(exps)
    if one_gap and (
            (z.size > 1 or z.dtype.kind != "c") and np.promote_types(z.dtype, cvals.dtype) == z.dtype
            if isinstance(z, np.ndarray) and isinstance(cvals, np.ndarray) else
            np.result_type(z, cvals) == np.asarray(z).dtype
            and (np.size(z) > 1 or not np.iscomplexobj(z))):
        # (one complex element: numpy's in-place product of it can differ
        # in the last bit from the out-of-place one; not taken.  Arrays: the
        # result type of two arrays is the promotion of their dtypes)
        return _p_and_dp_one_gap(z, cvals, gaps)
    cache = {}
    acc = accd = None  # 1 and 0: the leading (monic) term
    ops = 0  # elementwise operations (the profile's work count)
    flat = np.ndim(z) == 1
    for j in range(1, len(exps)):
        g = gaps[j - 1]
        c = cvals[:, j] if flat else cvals[:, j, None]
        if acc is None:  # first step: acc = z^g + c, accd = g z^(g-1)
            if g == 1:
                accd = np.ones_like(z)
                acc = z + c
                ops += 2
            else:
                zg1 = _ipow(z, g - 1, cache)
                accd = g * zg1
                acc = zg1 * z
                acc += c
                ops += 3
        elif g == 1:
            accd = accd * z
            accd += acc
            acc = acc * z
            acc += c
            ops += 4
        else:
            zg1 = _ipow(z, g - 1, cache)
            zg = zg1 * z
            t = acc * zg1
            t *= g  # (g * x: the product commutes, bitwise)
            accd = accd * zg
            accd += t
            acc = acc * zg
            acc += c
            ops += 7
    if _prof._REC is not None:
        ops += len(cache) - (1 in cache)  # one product per power of z formed
        _prof.work("c" if np.iscomplexobj(z) else "r", ops * np.size(acc), ops)
    return acc, accd


def _p_and_dp_one_gap(z, cvals, gaps):
    """:func:`_p_and_dp` when at most one gap ``g`` of the exponents exceeds 1
    (a delay line ``z^e T(z) + c``) and ``p`` has ``z``'s dtype: the same
    IEEE operations on the same operands in the same order, written in place
    on arrays this call made (``z^(g - 1)`` by :func:`_chain` in one
    buffer; ``1 * z`` taken as ``z`` for real ``z``, where the product is
    exact), so the same values with fewer temporaries."""
    ops = 0
    nchain = 0
    flat = np.ndim(z) == 1
    real = not np.iscomplexobj(z)
    acc = accd = None
    one = False  # accd is the array of ones (not formed for real z)
    for j, g in enumerate(gaps, 1):
        c = cvals[:, j] if flat else cvals[:, j, None]
        if g > 1:
            if g == 2:
                zg1 = z
            else:
                plan = _chain(g - 1)
                nchain = len(plan)
                zg1 = z * z  # (_ipow(z, 2) = z * z, the first squaring)
                for sq in plan[1:]:
                    if sq:
                        np.multiply(zg1, zg1, out=zg1)
                    else:
                        np.multiply(zg1, z, out=zg1)
        if acc is None:  # first step: acc = z^g + c, accd = g z^(g-1)
            if g == 1:
                if real:
                    one = True
                else:
                    accd = np.ones_like(z)
                acc = z + c
                ops += 2
            else:
                accd = g * zg1
                acc = zg1 * z
                acc += c
                ops += 3
        elif g == 1:
            if one:  # accd = 1 * z + acc, 1 * z = z exactly (real z)
                accd = z + acc
                one = False
            else:
                accd *= z
                accd += acc
            acc *= z
            acc += c
            ops += 4
        else:
            zg = zg1 * z
            if one:
                accd = np.ones_like(z)
                one = False
            if zg1 is z:
                t = acc * zg1
            else:
                t = np.multiply(acc, zg1, out=zg1)
            t *= g  # (g * x: the product commutes, bitwise)
            accd *= zg
            accd += t
            acc *= zg
            acc += c
            ops += 7
    if one:
        accd = np.ones_like(z)
    if _prof._REC is not None:
        ops += nchain  # one product per power of z formed
        _prof.work("c" if np.iscomplexobj(z) else "r", ops * np.size(acc), ops)
    return acc, accd


def _abs_sum(x, acoef, exps):
    """``sum_k |c_k| x^k`` for ``x >= 0`` (real sparse Horner)."""
    cache = {}
    acc = None
    for j in range(1, len(exps)):
        g = int(exps[j - 1] - exps[j])
        xg = x if g == 1 else _ipow(x, g, cache)
        acc = (xg if acc is None else acc * xg) + acoef[:, j, None]
    return acc


def _certified_radius(cvals, exps, nd, z0, sep0, tol=_RHO_TOL, crel=0.0):
    """Spectral radius of monic polynomials by certified Newton polishing.

    Every root is polished from its warm start ``z0`` (m, nd) by Newton's
    method.  For any ``z``, the disc ``|w - z| <= nd |p(z)/p'(z)|`` holds at
    least one root (``p'/p = sum 1/(z - r_i)``); when the ``nd`` discs are
    pairwise disjoint they hold exactly one root each, i.e. every root.
    Disjointness is checked against the warm start: with
    ``eta = max_i(|z_i - z0_i| + r_i)`` the discs lie in balls of radius
    ``eta`` about the distinct points ``z0_i``, disjoint when
    ``2 eta < min_{i != j} |z0_i - z0_j|``.

    ``sep0`` (m,) is that minimum separation of the warm start.  The disc
    radii include a rounding bound of the evaluation,
    ``nd * gamma * sum_k |c_k| |z|^k / |p'(z)|`` with
    ``gamma = 10 (nd + 1) eps`` (the Horner error bound, with slack for
    complex arithmetic and the rounding of the coefficients) plus ``crel``,
    a bound on the coefficients' own relative error.

    Returns
    -------
    rho : ndarray (m,)
        ``max |z|`` after polishing.
    ok : ndarray of bool (m,)
        Certified: discs disjoint and ``|rho - rho_true| <= tol max(1, rho)``.
    """
    m = z0.shape[0]
    zout = np.array(z0, dtype=complex)
    cen = zout.copy()
    rad = np.full(zout.shape, np.inf)
    adp = np.zeros(zout.shape)
    # tolerance scale from the warm start (the final check uses the result)
    with np.errstate(all="ignore"):
        thr = tol * np.maximum(1.0, np.max(np.abs(zout), axis=1))
    idx = np.arange(m)
    za, ca = zout, cvals
    for _ in range(_NEWTON_MAX_ITER):
        if idx.size == 0:
            break
        with np.errstate(all="ignore"):  # diverging points are caught below
            p, dp = _p_and_dp(za, ca, exps)
            step = p / dp
            astep = np.abs(step)
            e = np.max(astep, axis=1)  # nan or inf where not finite
            finite = np.isfinite(e)
            done = ~finite | (2.0 * nd * e <= thr[idx])
            znew = za - step
        if np.any(done):
            di = idx[done]
            cen[di] = za[done]
            rad[di] = np.where(finite[done, None], nd * astep[done], np.inf)
            adp[di] = np.abs(dp[done])
            zout[di] = znew[done]
            keep = ~done
            idx = idx[keep]
            za, ca = znew[keep], ca[keep]
        else:
            za = znew
    if idx.size:  # not converged: fall back
        zout[idx] = za
        rad[idx] = np.inf
    # rounding bound of the evaluation at the final centres
    gamma = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    with np.errstate(all="ignore"):
        bound = _abs_sum(np.abs(cen), np.abs(cvals), exps)
        rad = rad + nd * gamma * bound / adp
    rad[~np.isfinite(rad)] = np.inf
    with np.errstate(all="ignore"):
        rho = np.max(np.abs(zout), axis=1)
    err = 2.0 * np.max(rad, axis=1)
    ok = np.isfinite(err) & (err <= tol * np.maximum(1.0, rho))
    if nd > 1:
        eta = np.max(np.abs(cen - z0) + rad, axis=1)
        ok &= 2.0 * eta < sep0
    return rho, ok


def _min_separation(roots):
    """Smallest distance between two roots of each row (m, k) -> (m,)."""
    k = roots.shape[-1]
    if k < 2:
        return np.full(roots.shape[0], np.inf)
    d = np.abs(roots[:, :, None] - roots[:, None, :])
    d[:, np.arange(k), np.arange(k)] = np.inf
    return d.min(axis=(1, 2))


def _sparse_horner(z, cs, exps):
    """``p(z)`` and ``p'(z)`` of a monic sparse polynomial, elementwise.

    ``p(z) = sum_j cs[j] z**exps[j]`` with ``cs[0] = 1`` and ``exps``
    descending (last 0); each ``cs[j]`` is a float (the same in every cell)
    or an array shaped like ``z``.  Works for real ``z`` as well (the
    rounding bound evaluates ``sum |c_j| x**e_j`` with it).
    """
    cache = {}
    acc = accd = None  # accd = None: still the scalar 1 of the leading term
    ops = 0  # elementwise operations (the profile's work count)
    # acc and accd are this call's own arrays after the first step: updated
    # in place (the same operations on the same operands in the same order)
    # when z and every array coefficient share acc's dtype and shape
    inplace = np.ndim(z) > 0 and all(
        isinstance(c, float) or (isinstance(c, np.ndarray) and c.shape == z.shape
                                 and c.dtype == z.dtype) for c in cs[1:])
    for j in range(1, len(exps)):
        g = int(exps[j - 1] - exps[j])
        c = cs[j]
        if acc is None:  # acc = z^g + c, accd = g z^(g-1)
            if g == 1:
                acc = z + c
                ops += 1
            else:
                zg1 = _ipow(z, g - 1, cache)
                accd = g * zg1
                acc = zg1 * z + c
                ops += 3
            inplace = inplace and acc.dtype == z.dtype and acc.shape == z.shape
            continue
        if inplace:
            if g == 1:
                if accd is None:
                    accd = z + acc
                else:
                    np.multiply(accd, z, out=accd)
                    np.add(accd, acc, out=accd)
                np.multiply(acc, z, out=acc)
                np.add(acc, c, out=acc)
                ops += 4
            else:
                zg1 = _ipow(z, g - 1, cache)
                zg = _ipow(z, g, cache)
                t = acc * zg1
                np.multiply(g, t, out=t)
                if accd is None:
                    accd = np.add(zg, t, out=t)
                else:
                    np.multiply(accd, zg, out=accd)
                    np.add(accd, t, out=accd)
                np.multiply(acc, zg, out=acc)
                np.add(acc, c, out=acc)
                ops += 6
            continue
        if g == 1:
            accd = (z if accd is None else accd * z) + acc
            acc = acc * z + c
            ops += 4
        else:
            zg1 = _ipow(z, g - 1, cache)
            zg = _ipow(z, g, cache)
            accd = (zg if accd is None else accd * zg) + g * (acc * zg1)
            acc = acc * zg + c
            ops += 6
    if accd is None:
        accd = np.ones_like(acc)
    if _prof._REC is not None:
        ops += len(cache) - (1 in cache)  # one product per power of z formed
        _prof.work("c" if np.iscomplexobj(acc) else "r", ops * np.size(acc), ops)
    return acc, accd


def _schur_cohn_count(X0, X1, R, nd):
    r"""Zeros inside the unit circle, certified over a box of polynomials.

    The box holds the real polynomials ``sum_j (X0[j] + X1[j] t + r_j) w^j``
    for every ``|t| <= 1`` (one parameter shared by all coefficients: affine
    arithmetic) and ``|r_j| <= R[j]``; arrays ``(nd + 1, m)``, ascending
    powers, ``m`` boxes side by side.  The Schur-Cohn recursion
    ``T p = p(0) p - a_n p^*`` (real coefficients, formal degree ``n``,
    then ``n - 1``, ...) is run on the centre and its deviation, the
    nonlinear and rounding terms going into the radius.  The Schur-Cohn
    count (M. Marden, Geometry of Polynomials, 2nd ed. 1966, on the
    Schur-Cohn algorithm; checked in the tests against polynomials built
    from known roots): when every ``delta_j = T^j p(0)`` is nonzero,
    ``p`` has no zero on ``|w| = 1`` and the number of zeros inside is the
    number of negative products ``delta_1 ... delta_j``.  A box is certified
    when the sign of every ``delta_j`` is the same over the whole box; then
    every polynomial of the box has that count.  Each stage is scaled by
    ``1 / max(|p(0)|, |a_n|)`` (positive scalings keep every sign).

    Returns ``(count, ok)``, arrays ``(m,)``.
    """
    m = X0.shape[1]
    neg = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=np.int64)
    ok = np.ones(m, dtype=bool)
    u4 = 4.0 * _U
    with np.errstate(all="ignore"):  # failures end as nan/inf: not certified
        for n in range(nd, 0, -1):
            AX0, AX1 = np.abs(X0), np.abs(X1)
            P = AX0 + AX1
            ends = [0, n]
            s = np.maximum(AX0[0], AX0[n])
            ok &= s > 0
            f = 1.0 / s
            e0, e1 = X0[ends] * f, X1[ends] * f  # (2, m): p(0) and a_n
            E1, Ea = AX1[ends] * f, P[ends] * f
            er = R[ends] * f * (1.0 + u4) + _U * Ea
            (a0, c0), (a1, c1), (A1, C1) = e0, e1, E1
            (Aa, Ac), (ar, cr) = Ea, er
            x0, x1, xr, ax1, px = X0[:n], X1[:n], R[:n], AX1[:n], P[:n]
            y0, y1, yr, ay1, py = X0[n:0:-1], X1[n:0:-1], R[n:0:-1], AX1[n:0:-1], P[n:0:-1]
            n0 = a0 * x0 - c0 * y0
            n1 = (a0 * x1 + a1 * x0) - (c0 * y1 + c1 * y0)
            ga, gc = ar + u4 * Aa, cr + u4 * Ac
            nr = (A1 * ax1 + (Aa + ar) * xr + ga * px
                  + C1 * ay1 + (Ac + cr) * yr + gc * py) * (1.0 + 32.0 * _U)
            X0, X1, R = n0, n1, nr
            d = X0[0]
            ok &= np.abs(d) > np.abs(X1[0]) + R[0]
            neg ^= d < 0
            count += neg
    return count, ok


def _schur_cohn_point(X0, R, nd):
    """:func:`_schur_cohn_count` for single polynomials (no ``t`` term).

    ``X0`` (nd + 1, m) ascending coefficients, ``R`` their error radii
    (rounding); the same recursion and error bound without the affine
    part, about half the work.  Returns ``(count, ok)``.
    """
    m = X0.shape[1]
    neg = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=np.int64)
    ok = np.ones(m, dtype=bool)
    u4 = 4.0 * _U
    with np.errstate(all="ignore"):
        for n in range(nd, 0, -1):
            AX = np.abs(X0)
            s = np.maximum(AX[0], AX[n])
            ok &= s > 0
            f = 1.0 / s
            a0, c0 = X0[0] * f, X0[n] * f
            Aa, Ac = AX[0] * f, AX[n] * f
            ar = R[0] * f * (1.0 + u4) + _U * Aa
            cr = R[n] * f * (1.0 + u4) + _U * Ac
            n0 = a0 * X0[:n] - c0 * X0[n:0:-1]
            nr = ((Aa + ar) * R[:n] + (ar + u4 * Aa) * AX[:n]
                  + (Ac + cr) * R[n:0:-1] + (cr + u4 * Ac) * AX[n:0:-1]) * (1.0 + 16.0 * _U)
            X0, R = n0, nr
            d = X0[0]
            ok &= np.abs(d) > R[0]
            neg ^= d < 0
            count += neg
    return count, ok


def _dominant_of_roots(roots):
    """Dominant root (``Im >= 0``), its multiplicity class and the next radius.

    Returns ``(z, k, rho1, rho2)``: ``k = 1`` for a real dominant root,
    2 for a complex pair (``|Im z| > 1e-10 |z|``); ``rho2`` the largest
    modulus of the other ``nd - k`` roots (0 if none).
    """
    m, nd = roots.shape
    mod = np.abs(roots)
    order = np.argsort(-mod, axis=1)
    ms = np.take_along_axis(mod, order, axis=1)
    z = roots[np.arange(m), order[:, 0]]
    z = np.where(z.imag < 0, z.conj(), z)
    real = np.abs(z.imag) <= 1e-10 * ms[:, 0]
    z = np.where(real, z.real + 0j, z)
    k = np.where(real, 1, 2)
    pad = np.concatenate([ms, np.zeros((m, 2))], axis=1)
    rho2 = np.where(real, pad[:, 1], pad[:, 2])
    return z, k, ms[:, 0], rho2


def _disc_bound(z, p, dp, cs, fam):
    """``|z|`` and the radius ``e`` of the Newton inclusion disc about ``z``."""
    nd = fam["nd"]
    az = np.abs(z)
    if _prof._REC is not None:  # the moduli here, 9 real operations below
        _prof.work("f", 3 * z.size, 3)
        _prof.work("r", 9 * z.size, 9)
    S, dS = _sparse_horner(az, [abs(c) for c in cs], fam["exps"])
    gamma = 10.0 * (nd + 1) * np.finfo(float).eps + fam.get("crel", 0.0)
    # den = |p'| - gamma S', e = nd (|p| + gamma S) / den (1 + 16 u) (nan where
    # den <= 0, then inf), in place: the same operations in the same order
    den = np.abs(dp)
    np.subtract(den, np.multiply(dS, gamma, out=dS), out=den)
    np.copyto(den, np.nan, where=~(den > 0))
    e = np.abs(p)
    np.add(e, np.multiply(S, gamma, out=S), out=e)
    np.multiply(e, nd, out=e)
    np.divide(e, den, out=e)
    # (1 + 16 u): the rounding of these few operations, so e is an upper bound
    np.multiply(e, 1.0 + 16.0 * _U, out=e)
    e[~np.isfinite(e)] = np.inf
    return az, e


#: A Newton step of at most this fraction of ``|z|`` ends the polish with
#: :func:`_step_disc` (in the quadratic regime the next step would be at
#: the rounding).  1e-8 moved 847 of the README rcm/human map's radii by
#: 1e-15..1e-12 against the former 1e-15 rule; 1e-9 moves 6 by > 1e-15
#: (<= 1.4e-13), at the same speed.
_STEP_STOP = 1e-9


def _step_disc(adp, a_z, a_s, S, dS, nd, crel, tight=False):
    r"""Newton inclusion radius about ``z' = fl(z - step)`` without
    evaluating ``p`` there.

    ``adp = |p'(z)|`` as computed (:func:`_p_and_dp`: the errors of the
    computed ``p(z)``, ``p'(z)`` at most ``gamma S``, ``gamma S'``, ``S =
    sum |c_j| |z|^{e_j}`` and ``S'`` its derivative, ``S``, ``dS`` given;
    ``gamma = 10 (nd + 1) eps + crel`` as every disc here), ``step =
    fl(p(z) / p'(z))``, ``a_z = |z|``, ``a_s = |step|`` (arrays of one
    shape).  With ``Delta = z' - z`` (``|Delta| <= |step| + u (|z| +
    |step|)``) Taylor's theorem gives

    .. math:: |p(z')| \le |p(z) + p'(z) \Delta| + \tfrac12 |\Delta|^2 M_2,
              \qquad |p'(z')| \ge |p'(z)| - |\Delta| M_2,

    ``M_2`` a bound of ``|p''|`` on the segment: ``|p''(w)| <= nd (nd - 1)
    S(rho) / |z|^2`` for ``|w| <= rho = |z| + |Delta|``, and ``S(rho) <= S
    (rho / |z|)^nd <= S / (1 - nd |Delta| / |z|)`` (the true coefficients'
    moduli within ``1 + crel`` of the computed).  ``|p(z) + p'(z) Delta| <=
    |p'(z)| (16 u |step| + u (|z| + |step|)) + gamma S + gamma S' |Delta|``
    (the division's and the subtraction's rounding, and the evaluation
    errors).  The disc ``nd |p(z')| / |p'(z')|`` about ``z'`` holds a root
    (``p'/p = sum 1/(z - r_i)``).  Returns the radius (inf where a
    denominator is not positive or ``nd |Delta| >= |z| / 2``); with
    ``tight``, also where the step's own terms (``gamma S' |Delta| +
    |Delta|^2 M_2 / 2``) exceed the evaluation's rounding ``gamma S``: there
    the new iterate is not yet as close as the rounding allows (a near-double
    root, where Newton is slower)."""
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    with np.errstate(all="ignore"):
        # the expressions below written as in-place updates of fresh
        # temporaries (the same IEEE operations in the same order, so the
        # same values; fewer arrays allocated)
        zs = a_z + a_s
        dl = zs * (2.0 * _U)
        dl += a_s
        dl *= 1.0 + 1e-12  # dl = (a_s + 2 u (a_z + a_s)) (1 + 1e-12)
        x = dl * nd
        x /= a_z  # x = nd dl / a_z
        M2 = S * (nd * (nd - 1.0))
        M2 *= 1.0 + crel
        M2 *= 1.0 + 1e-12
        q = a_z * a_z
        q *= 1.0 - x
        M2 /= q  # M2 = nd (nd - 1) S (1 + crel) (1 + 1e-12) / ((1 - x) a_z^2)
        gdS = dS * g
        own = gdS * dl
        t = dl * 0.5
        t *= dl
        t *= M2
        own += t  # own = g dS dl + 0.5 dl dl M2
        gS = S * g
        num = a_s * (16.0 * _U)
        zs *= _U
        num += zs
        num *= adp
        num += gS
        num += own  # num = adp (16 u a_s + u (a_z + a_s)) + g S + own
        den = adp - gdS
        t = dl * M2
        den -= t  # den = adp - g dS - dl M2
        good = den > 0
        good &= x < 0.5
        if tight:
            good &= own <= gS
        np.copyto(den, np.nan, where=~good)
        e = num * nd
        e /= den
        e *= 1.0 + 16.0 * _U  # e = nd num / den (1 + 16 u)
    e[~np.isfinite(e)] = np.inf
    if _prof._REC is not None:
        _prof.work("r", 26 * np.size(e), 26)
    return e


def _circle_count(a, dev, K):
    r"""Zeros inside the unit circle of a box of polynomials, by the argument principle.

    ``a`` (m, nd + 1) ascending real coefficients of the centre polynomial
    ``p``, ``dev`` (m, nd + 1) >= 0 half-widths: the box holds every
    polynomial with ``|c_j - a_j| <= dev_j``.  ``p`` is sampled at the ``K``
    roots of unity (one FFT, ``K > 4 nd``).  On the arc from one sample
    ``w_l`` to the next, every polynomial ``q`` of the box satisfies
    ``|q(w) - p(w_l)| <= delta`` with

    .. math:: \delta = \frac{2\pi}{K} \sum_j j (|a_j| + dev_j) + \sum_j dev_j
              + \epsilon_{\rm FFT},
              \qquad \epsilon_{\rm FFT} = 10 \log_2 K \sqrt{K}\, u \sum_j |a_j|

    (the ``theta``-derivative of ``q(e^{i theta})`` is at most
    ``sum_j j |c_j|``; the FFT error bound is Higham's, Accuracy and
    Stability of Numerical Algorithms, 2nd ed., sec. 24.1, with slack).  When
    every computed sample has modulus ``> delta``, no polynomial of the box
    vanishes on the circle and the image of each arc lies in a disc that
    excludes 0, so the winding number of every polynomial of the box is the
    sum of the principal arguments of consecutive sample ratios over
    ``2 pi``: its number of zeros inside the circle.  The same holds for the
    reversed polynomials ``w^nd q(1/w)`` (whose zeros inside are the zeros
    of ``q`` outside; their samples are ``w_l^nd`` times the conjugates), with
    ``sum_j (nd - j)(|a_j| + dev_j)`` in ``delta``: much smaller when the top
    coefficients dominate on the circle, as for a long delay line.  A box is
    decided when either orientation holds.

    Returns ``(count, ok)``, arrays ``(m,)``: the zeros inside where ``ok``
    (-1 where not: no winding number is formed for an undecided row).
    """
    nd = a.shape[1] - 1
    if K <= 4 * nd:
        raise ValueError(f"K={K} must exceed 4 times the degree {nd}")
    j = np.arange(nd + 1)
    A = np.abs(a)
    with np.errstate(all="ignore"):
        common = (dev.sum(axis=1) + 10.0 * math.log2(K) * math.sqrt(K) * _U * A.sum(axis=1))
        Ad = A + dev
        d_fwd = ((2.0 * np.pi / K) * (Ad @ j) + common) * (1.0 + 1e-12)
        d_rev = ((2.0 * np.pi / K) * (Ad @ (nd - j)) + common) * (1.0 + 1e-12)
        v = np.fft.fft(a, n=K, axis=1)  # p(conj(w_l)): the circle clockwise
        if _prof._REC is not None:  # the FFT; |v|, the ratios and their angles
            mk = a.shape[0] * K
            _prof.work("fft", mk * math.log2(K), 1)
            _prof.work("f", mk, 1)
            _prof.work("c", 2 * mk, 2)
            _prof.work("a", mk, 1)
        av = np.abs(v)
        vmin = av.min(axis=1)
        ok_f = (vmin > d_fwd) & np.isfinite(d_fwd)
        # reversed samples: w_l^nd conj(p(conj w_l)) (a unit factor: 4 u relative)
        ok_r = (vmin * (1.0 - 8.0 * _U) > d_rev) & np.isfinite(d_rev) & ~ok_f
        # the winding numbers of the decided rows only (-1 on the others:
        # the callers read ``count`` where ``ok`` only); each row's angles
        # and their sum are its own, the same with or without the others
        count = np.full(a.shape[0], -1, dtype=np.int64)
        f = np.flatnonzero(ok_f)
        if f.size:
            vf = v if f.size == v.shape[0] else v[f]
            turn = np.angle(np.roll(vf, -1, axis=1) / vf).sum(axis=1)
            count[f] = -np.rint(turn / (2.0 * np.pi)).astype(np.int64)
        if ok_r.any():
            r = np.flatnonzero(ok_r)
            ph = np.exp(2j * np.pi * ((nd * np.arange(K)) % K) / K)
            vr = np.conj(v[r] * ph)  # reversed polynomial at conj(w_l), clockwise
            tr = np.angle(np.roll(vr, -1, axis=1) / vr).sum(axis=1)
            count[r] = nd + np.rint(tr / (2.0 * np.pi)).astype(np.int64)
    return count, ok_f | ok_r
