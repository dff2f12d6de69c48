r"""Rigorous enclosures of determinants and bilinear forms of inverses (stacked
complex matrices), for the tick model's polynomial family (audit13).

:mod:`analysis.robust_ctrl` needs, at every point ``s`` of a circle, the
values ``chi_j(s) = det(s I - M_j)`` and ``n_j(s) = c' adj(s I - M_j)
beta(s)`` of ``d + 1`` tick matrices ``M_j = M_0 + u f_j'`` (rank one in the
operator).  Their floating-point rounding was estimated from two
evaluations (audit9 named it, "rounding": ``"estimated"``).  This module
bounds it.

Theorem (a posteriori enclosure; S. M. Rump, "Verification methods:
rigorous results using floating-point arithmetic", Acta Numerica 19 (2010),
Sec. 10.7 for the preconditioned determinant)
------------------------------------------------------------------------
Let ``X~`` be a complex ``n x n`` float matrix and ``G >= 0`` entrywise.
From the floating-point LU factorisation ``X~[q] ~ L U`` (rows permuted by
``q``), set ``R_L`` = a computed inverse of ``L`` made exactly unit lower
triangular, ``R_U`` = a computed inverse of ``U`` made exactly upper
triangular (any matrices of that shape: they are only preconditioners, their
own accuracy is never assumed).  For every ``Y`` with ``|Y - X~| <= G``:

1. ``B_Y = R_L Y[q] R_U`` satisfies ``|B_Y - B~| <= E_B``, ``B~ =
   fl(fl(R_L X~[q]) R_U)``, ``E_B = (c |C~| + |R_L| (c |X~[q]| + G[q]))
   |R_U|`` with ``C~ = fl(R_L X~[q])`` and ``c = 1.5 gamma_{n+1}``
   (``gamma_k = k u / (1 - k u)``, ``u = 2^-53``): the complex products are
   four real ones (:func:`_cmm`), each real inner product of length ``n`` in
   any order within ``gamma_n |x|'|y|`` (N. J. Higham, Accuracy and
   Stability of Numerical Algorithms, 2nd ed., 2002, eq. (3.5), with or
   without fused multiply-adds), one more rounding for the sum of two, and
   ``|x_r||y_r| + |x_i||y_i| <= |x||y|``: each part within ``gamma_{n+1}
   |X||Y|``, the modulus within ``sqrt(2) gamma_{n+1} <= c``.  So ``|C~ -
   R_L X~[q]| <= c |R_L||X~[q]|`` and ``|B~ - C~ R_U| <= c |C~||R_U|``; the
   perturbation adds ``|R_L| G[q] |R_U|``.
2. ``F = B_Y - I`` has ``|F| <= Fb = |B~ - I| + E_B``.  With ``f = ||Fb||_inf
   < 1`` every eigenvalue ``l`` of ``F`` has ``|l| <= f`` and ``log det(I +
   F) = tr F + sum_i r(l_i)``, ``|r(l)| <= |l|^2 / (2 (1 - |l|))``, and
   ``sum_i |l_i|^2 <= ||F||_F^2`` (Schur), so ``|det B_Y - 1| <= e^L - 1``,
   ``L = sum_i Fb_ii + ||Fb||_F^2 / (2 (1 - f))``.
3. ``det Y = det(P_q) det(B_Y) / prod_i (R_U)_ii`` (``det R_L = 1``; ``det
   P_q = +-1`` the permutation's sign), so ``|det Y - d~| <= |d~| ((1 +
   g)(e^L - 1) + g)`` with ``d~`` the computed ``det(P_q) / prod (R_U)_ii``
   and ``g = gamma_{3 n + 11}`` (``n - 1`` complex products, each within
   ``sqrt(2) gamma_2 <= 3 u``, and one complex division, taken within
   ``8 u``: numpy's Smith-type division).
4. For vectors ``w`` (rows of ``W``, exact) and ``v`` (columns of ``V~``,
   ``|V - V~| <= rV``): ``w' Y^{-1} v = w~' B_Y^{-1} v~`` with ``w~ = w R_U``,
   ``v~ = R_L V[q]``, and ``B_Y^{-1} = I - F B_Y^{-1}``, ``||B_Y^{-1}||_inf
   <= 1 / (1 - f)``, so ``|B_Y^{-1} v~| <= |v~| + Fb 1 max|v~| / (1 - f)``
   and ``|w' Y^{-1} v - fl(w~' v~)| <= c |w~|'|v~| + |w~|' r_v + r_w' |v~| +
   r_w' r_v + a' Fb y + a' Fb Fb 1 max(y) / (1 - f)`` with ``a = |w~| + r_w``,
   ``y = |v~| + r_v``, ``r_w = c |w||R_U|``, ``r_v = c |R_L||V~[q]| + |R_L|
   rV[q]``.

Every bound is itself evaluated in floating point from non-negative terms
and raised by :func:`_up` (times ``1 + gamma_{k+2}`` for ``k`` roundings,
plus a multiple of ``2^-1022`` for underflow).  Assumptions: IEEE double
arithmetic rounding to nearest; the matrix products are inner products in
some order (BLAS ``zgemm``/``dgemm`` or numpy's loops; no Strassen or 3M
algorithm); no overflow (a non-finite bound or ``f >= 1`` gives an infinite
radius: nothing is claimed there).  What ``G`` must cover (the construction
of ``X~`` from the model, the points ``s``) is the caller's
(:mod:`analysis.robust_ctrl`'s docstring).
"""

from __future__ import annotations

import numpy as np

__all__ = []

_U = 2.0 ** -53
_TINY = 2.0 ** -1022


def _gamma(k):
    return k * _U / (1.0 - k * _U)


def _up(x, k):
    """Upper bound of a non-negative quantity computed with ``k`` roundings."""
    return x * (1.0 + _gamma(k + 2)) + (k + 2) * _TINY


def _cmm(A, B):
    """Complex matrix product by four real ones (``Re = Ar Br - Ai Bi``, ``Im =
    Ar Bi + Ai Br``), so that its rounding is that of real inner products
    (:func:`_c`).  (numpy's stacked complex ``matmul`` took 12.8 s for 490
    products of 48 x 48 here, the real ones 0.02 s.)"""
    Ar, Ai = np.ascontiguousarray(A.real), np.ascontiguousarray(A.imag)
    Br, Bi = np.ascontiguousarray(B.real), np.ascontiguousarray(B.imag)
    re = Ar @ Br
    re -= Ai @ Bi
    im = Ar @ Bi
    im += Ai @ Br
    return re + 1j * im


def _c(n):
    """Relative bound of :func:`_cmm`'s entries against ``|A||B|`` for inner
    dimension ``n``: each real part is two inner products of length ``n`` and
    one sum, within ``gamma_{n+1} (|Ar||Br| + |Ai||Bi|) <= gamma_{n+1}
    |A||B|``; the modulus within ``sqrt(2) gamma_{n+1}``."""
    return 1.5 * _gamma(n + 1)


def lu_preconditioners(X):
    """``(q, R_L, R_U)`` of the stacked ``X`` (P, n, n): ``X[q] ~ L U``."""
    import scipy.linalg as sl

    perm, L, Uf = sl.lu(X, p_indices=True)          # X = L[perm] @ U
    n = X.shape[-1]
    q = np.argsort(perm, axis=-1)                   # X[q] = L @ U
    eye = np.eye(n)
    with np.errstate(all="ignore"):
        RL = np.tril(np.linalg.inv(L), -1) + eye
        try:
            RU = np.triu(np.linalg.inv(Uf))
        except np.linalg.LinAlgError:               # an exactly singular U somewhere
            RU = np.triu(np.linalg.pinv(Uf))
    sign = _perm_sign(perm)
    return q, RL, RU, sign


def _perm_sign(perm):
    """Sign of each permutation (P, n) (cycle parity, vectorised)."""
    P, n = perm.shape
    seen = np.zeros((P, n), dtype=bool)
    sign = np.ones(P)
    rows = np.arange(P)
    for start in range(n):
        length = np.zeros(P, dtype=np.int64)
        j = np.full(P, start)
        fresh = ~seen[rows, j]
        while np.any(fresh):
            seen[rows[fresh], j[fresh]] = True
            length += fresh
            j = np.where(fresh, perm[rows, j], j)
            fresh = fresh & ~seen[rows, j]
        sign *= np.where(length > 0, (-1.0) ** (np.maximum(length, 1) - 1), 1.0)
    return sign


def enclose(X, G, W, V, rV):
    r"""Enclosures valid for every ``Y`` with ``|Y - X| <= G`` (module theorem).

    Parameters
    ----------
    X : complex array (P, n, n)
    G : real array broadcastable to (P, n, n), ``>= 0``
    W : complex array (P, r, n) (exact rows ``w``), or None (no bilinear forms)
    V : complex array (P, n, t) (columns ``v``, each within ``rV`` of the true)
    rV : real array (P, n, t), ``>= 0``

    Returns
    -------
    det, det_rad : (P,) complex, (P,) real
        ``|det Y - det| <= det_rad``.
    Z, Z_rad : (P, r, t) complex, (P, r, t) real
        ``|w_i' Y^{-1} v_k - Z_ik| <= Z_rad_ik``.
    f : (P,) real
        ``||Fb||_inf`` (infinite radii where it is not below 1).
    """
    P, n = X.shape[0], X.shape[-1]
    c = _c(n)
    q, RL, RU, sign = lu_preconditioners(X)
    rows = np.arange(P)[:, None]
    Xq = X[rows, q]
    Gq = np.broadcast_to(G, X.shape)[rows, q]
    aRL, aRU = np.abs(RL), np.abs(RU)
    C = _cmm(RL, Xq)
    B = _cmm(C, RU)
    T = _up(aRL @ _up(c * np.abs(Xq) + Gq, 3), n)
    EB = _up(_up(c * np.abs(C) + T, 3) @ aRU, n)
    eye = np.eye(n)
    Fb = _up(np.abs(B - eye), 2) + EB
    f = _up(Fb.sum(axis=-1).max(axis=-1), n)
    diag = np.einsum("pii->p", Fb)
    fro2 = np.einsum("pij,pij->p", Fb, Fb)
    with np.errstate(all="ignore"):
        L = _up(diag + fro2 / (2.0 * (1.0 - f)), 2 * n * n + 4)
        tau = _up(np.expm1(L), 4)
        dRU = np.prod(np.diagonal(RU, axis1=-2, axis2=-1), axis=-1)
        det = sign / dRU
        g = _gamma(3 * n + 11)
        ad = np.abs(det)
        det_rad = _up(ad * ((1.0 + g) * tau + g), 6)
    bad = ~(f < 1.0) | ~np.isfinite(det_rad) | ~np.isfinite(det)
    if W is None:
        return det, np.where(bad, np.inf, det_rad), None, None, f
    # bilinear forms
    Vq = V[rows, q]
    rVq = rV[rows, q]
    wt = _cmm(W, RU)
    r_w = _up(c * (np.abs(W) @ aRU), n)
    vt = _cmm(RL, Vq)
    r_v = _up(_up(c * (aRL @ np.abs(Vq)), n) + aRL @ rVq, n + 2)
    Z = _cmm(wt, vt)
    awt, avt = np.abs(wt), np.abs(vt)
    with np.errstate(all="ignore"):
        lin = _up(c * (awt @ avt) + awt @ r_v + r_w @ avt + r_w @ r_v, 3 * n + 6)
        # |B^-1 v~| <= |v~| + Fb 1 max|v~| / (1 - f), so |w~' F B^-1 v~| <=
        # |w~|' Fb |v~| + |w~|' Fb Fb 1 max|v~| / (1 - f)
        aw = awt + r_w
        y = _up(avt + r_v, 1)
        first = _up(_up(aw @ Fb, n) @ y, n)
        Fb1 = _up(Fb.sum(axis=-1), n)
        wff = _up(aw @ _up(Fb @ Fb1[..., None], n), n)[..., 0]                      # (P, r)
        vmax = y.max(axis=-2)                                                       # (P, t)
        sec = _up(first + wff[..., :, None] * vmax[..., None, :]
                  / (1.0 - f)[:, None, None], 6)
        Z_rad = lin + sec
    det_rad = np.where(bad, np.inf, det_rad)
    Z_rad = np.where(bad[:, None, None], np.inf, Z_rad)
    return det, det_rad, Z, Z_rad, f


# --------------------------------------------------------------------------
# ball arithmetic on complex scalars (arrays): (mid, rad), rounding included
# --------------------------------------------------------------------------
def bmul(a, ra, b, rb):
    """``(a, ra) * (b, rb)``: the product ball (complex product rounding ``2 u``)."""
    m = a * b
    aa, ab = np.abs(a), np.abs(b)
    return m, _up(aa * rb + ra * ab + ra * rb + 2.0 * _U * aa * ab, 6)


def badd(a, ra, b, rb, sign=1.0):
    """``(a, ra) + sign (b, rb)``."""
    m = a + sign * b
    return m, _up(ra + rb + _U * np.abs(m), 3)
