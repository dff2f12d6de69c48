r"""Unit-circle crossings of a rank-``m`` gain family ``A - g B C``, at any size.

A real ``A(g)`` has a root on the unit circle at ``e^{jw}`` exactly when it
also has ``e^{-jw} = 1/e^{jw}``, so ``A(g) \otimes A(g) - I`` is singular
(Stephanos' theorem; :func:`analysis.loops.family_gain_intervals` solves
that ``n^2``-sized quadratic eigenvalue problem directly, which limits it to
24 states: a ``2 n^2 = 1152``-dimensional QZ there, ~10 s, ``O(n^6)``).
The limit is the size, not the conditioning of anything.  Here the family's
rank is used instead.  With a reference gain ``g_0`` and ``P = A(g_0)``,
``A(g_0 + r) = P + r A_1``, ``A_1 = -B C``:

.. math::

    A(g)\otimes A(g) - I = K_0 + r K_1 + r^2 K_2, \quad K_0 = P \otimes P - I,

    K_1 = P \otimes A_1 + A_1 \otimes P = U_1 V_1, \quad
    K_2 = A_1 \otimes A_1 = U_2 V_2,

with ``U_1 = -[P \otimes B, B \otimes P]``, ``V_1 = [I \otimes C; C \otimes
I]`` (rank ``2 n m``) and ``U_2 = B \otimes B``, ``V_2 = C \otimes C`` (rank
``m^2``).  When ``K_0`` is invertible (no two roots of ``P`` with product 1:
``g_0`` is chosen where ``min |lambda_i lambda_j - 1|`` is largest among
trial gains, e.g. inside a stable piece, where it is at least ``1 -
rho(P)^2``), Sylvester's determinant identity gives

.. math::

    \det(K_0 + U D(r) V) = \det K_0 \, \det(I + D(r) H), \qquad
    H = V K_0^{-1} U,\; D(r) = \mathrm{diag}(r I_{2nm}, r^2 I_{m^2}),

an ``r = 2nm + m^2``-sized quadratic problem, linearised exactly (an
auxiliary ``w = r H_b x`` for the ``r^2`` rows) to the standard eigenvalue
problem of a matrix ``M`` of size ``2nm + 2m^2``: every crossing gain is
``g_0 - 1/mu`` for a real eigenvalue ``mu`` of ``M`` (and spurious real ones,
where two roots off the circle have product 1: harmless extra candidates,
as in the Kronecker method).  ``K_0^{-1}`` is applied by solving Stein
equations ``P X P^T - X = Y`` with one complex Schur form of ``P``
(Bartels-Stewart, batched over the right-hand sides; ``S(Y^T) = S(Y)^T``
halves the count to ``nm + m^2``): ``O(n^3 (nm + m^2))``.  Measured (load
~5): 94 states, ``m = 2`` (the helix tube with the operator) 1-3 s.

Residual of the Stein solves and the separation ``min |lambda_i lambda_j -
1|`` of the reference are returned: the candidate set is complete up to the
accuracy those allow (candidates are refined by brentq on the spectral
radius afterwards in :mod:`analysis.loops`, so only their completeness
matters, not their digits).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rank_m_crossings", "polish"]

#: Trial reference gains (times the loop's scale) for ``g_0``.
_TRIALS = np.geomspace(1e-3, 1e3, 13)

#: Relative imaginary part below which an eigenvalue counts as real (that
#: of analysis.loops.family_gain_intervals: near-multiple crossings make the
#: eigenvalues ill-conditioned, ~eps^(1/4); extra candidates are harmless).
_REAL_RTOL = 1e-3


def _stein_solve(T, Z, Ys):
    """``X`` with ``P X P^T - X = Y`` for each ``Y`` in ``Ys`` (k, n, n),
    ``P = Z T Z^H`` real (complex Schur form): with ``Xt = Z^H X Z``,
    ``T Xt T^H - Xt = Z^H Y Z``, solved column by column from the last
    (``(conj(T_jj) T - I) x_j = y_j - T sum_{l > j} conj(T_jl) x_l``)."""
    from scipy.linalg import solve_triangular

    n = T.shape[0]
    k = Ys.shape[0]
    Zh = Z.conj().T
    Yt = Zh @ Ys @ Z                                   # (k, n, n)
    Yc = np.ascontiguousarray(np.transpose(Yt, (2, 1, 0)))   # [col j][row i][rhs]
    Xc = np.zeros((n, n, k), dtype=complex)                  # [col j][row i][rhs]
    eye = np.eye(n)
    Tc = T.conj()
    for j in range(n - 1, -1, -1):
        rhs = Yc[j]
        if j + 1 < n:
            # sum_{l > j} conj(T_jl) x_l: (n - j - 1) columns of (n, k)
            acc = np.tensordot(Tc[j, j + 1:], Xc[j + 1:], axes=(0, 0))
            rhs = rhs - T @ acc
        Xc[j] = solve_triangular(Tc[j, j] * T - eye, rhs, lower=False, check_finite=False)
    Xt = np.transpose(Xc, (2, 1, 0))                   # (k, n rows, n cols)
    return Z @ Xt @ Zh


def _reference(A, BC, scale, bounds):
    """``g_0`` and its separation: the trial gain in ``bounds`` (or near it)
    with the largest ``min_{i,j} |lambda_i lambda_j - 1|``."""
    lo, hi = bounds
    trials = [float(x) for x in _TRIALS * scale]
    if math.isfinite(hi):
        trials += list(np.linspace(lo, hi, 9)[1:-1])
    else:
        trials += [lo + scale, 2 * abs(lo) + lo + scale]
    best = (-1.0, None)
    for g in trials:
        lam = np.linalg.eigvals(A - g * BC)
        sep = float(np.min(np.abs(np.multiply.outer(lam, lam) - 1.0)))
        # a stable reference inside the range first (K0 well conditioned,
        # the crossings at moderate r = g - g0, so the candidates keep their
        # digits), then the largest separation
        rank = (bool(lo < g < hi) and float(np.max(np.abs(lam))) < 1.0, sep)
        if best[1] is None or rank > best[0]:
            best = (rank, (g, sep))
    return best[1]


def polish(cands, rho, window=1e-4):
    """Candidates with the spectral radius within ``window`` of 1 but below
    ``1 - 1e-8`` (a crossing whose candidate lost digits: it would be taken
    for no crossing) replaced by the crossing beside them, found by brentq
    on ``rho - 1`` within ``window`` relative; every other one as it is."""
    from scipy.optimize import brentq

    c = np.asarray(sorted(cands), dtype=float)
    if c.size == 0:
        return []
    r = rho(c)
    out = []
    for x, rx in zip(c, r):
        out.append(float(x))
        if not (1.0 - window < rx < 1.0 - 1e-8):
            continue
        d = window * max(1.0, abs(x))
        for y in (x - d, x + d):
            ry = float(rho(np.array([y]))[0])
            if ry > 1.0:
                out.append(float(brentq(lambda t: float(rho(np.array([t]))[0]) - 1.0,
                                        min(x, y), max(x, y), xtol=1e-15 * max(1.0, abs(x)),
                                        rtol=4 * np.finfo(float).eps, maxiter=200)))
    return sorted(set(out))


def rank_m_crossings(A, B, C, bounds=(0.0, math.inf), *, scale=1.0):
    """Candidate gains ``g`` in ``bounds`` where ``A - g B C`` has a root on
    the unit circle (module docstring).

    Parameters
    ----------
    A : ndarray (n, n)
    B : ndarray (n, m)
    C : ndarray (m, n)
    bounds : (float, float)
    scale : float
        Typical size of ``g`` (trial reference gains ``1e-3 .. 1e3`` times it).

    Returns
    -------
    candidates : list of float
        Every crossing gain in ``bounds`` (a superset).
    info : dict
        ``g0`` (the reference gain), ``separation`` (``min |lambda_i
        lambda_j - 1|`` at ``g0``), ``stein_residual`` (largest relative
        residual of the Stein solves), ``size`` (of the eigenvalue problem).

    Examples
    --------
    ``a/(z - 1) R(phi)`` (two integrators coupled by a rotation): the roots
    ``1 - g a e^{+-j phi}`` cross at ``g = 2 cos(phi)/a``.

    >>> c, s = math.cos(0.5), math.sin(0.5)
    >>> R = 0.2 * np.array([[c, -s], [s, c]])
    >>> cands, info = rank_m_crossings(np.eye(2), R, np.eye(2))
    >>> any(abs(x - 2 * c / 0.2) < 1e-9 for x in cands)
    True
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    n, m = B.shape
    lo, hi = float(bounds[0]), float(bounds[1])
    BC = B @ C
    if n == 0 or not np.any(BC):
        return [], dict(g0=math.nan, separation=math.nan, stein_residual=0.0, size=0)
    from scipy.linalg import schur

    g0, sep = _reference(A, BC, scale, (lo, hi))
    P = A - g0 * BC
    T, Z = schur(P.astype(complex), output="complex")
    # right-hand sides: X1[a, b] = S(B_b P_a^T) (from P x B; B x P are their
    # transposes) and X3[b1, b2] = S(B_b2 B_b1^T) (from B x B), solved in
    # chunks; of each solution only V X is kept: (C X)[c, i], (X C^T)[i, c]
    # and (C X C^T)[c, d]
    def rhs(idx):
        out = np.empty((len(idx), n, n))
        for t, k in enumerate(idx):
            if k < n * m:
                a, b = divmod(k, m)
                out[t] = np.outer(B[:, b], P[:, a])
            else:
                b1, b2 = divmod(k - n * m, m)
                out[t] = np.outer(B[:, b2], B[:, b1])
        return out

    total = n * m + m * m
    CX = np.empty((total, m, n), dtype=complex)
    XCt = np.empty((total, n, m), dtype=complex)
    rel = 0.0
    chunk = max(1, int(2 ** 22 // max(n * n, 1)))
    for k0 in range(0, total, chunk):
        idx = list(range(k0, min(total, k0 + chunk)))
        Ys = rhs(idx)
        X = _stein_solve(T, Z, Ys)
        if not np.all(np.isfinite(X)):
            raise np.linalg.LinAlgError("Stein solve overflowed (no reference gain with "
                                        f"separated roots; separation {sep:.3g})")
        res = P @ X @ P.T - X - Ys
        rel = max(rel, float(np.max(np.abs(res)) / max(np.max(np.abs(Ys)), 1e-300)))
        CX[idx] = C @ X
        XCt[idx] = X @ C.T
    CXC = CX @ C.T

    def rows(cx, xct, cxc):
        # V applied to a solution X: (I x C) at i*m + c; (C x I) at c*n + i;
        # (C x C): (C X C^T)[c2, c1] at c1*m + c2
        r1 = np.transpose(cx, (0, 2, 1)).reshape(-1, n * m)
        r2 = np.transpose(xct, (0, 2, 1)).reshape(-1, m * n)
        r3 = np.transpose(cxc, (0, 2, 1)).reshape(-1, m * m)
        return np.concatenate([r1, r2, r3], axis=1)

    s1 = slice(0, n * m)
    R1 = rows(CX[s1], XCt[s1], CXC[s1])               # columns of P x B (a*m + b)
    # B x P: X^T, so C X^T = (X C^T)^T, X^T C^T = (C X)^T, C X^T C^T = (C X C^T)^T
    order = np.arange(n * m).reshape(n, m).T.reshape(-1)   # b*n + a -> a*m + b
    R2 = rows(np.transpose(XCt[s1], (0, 2, 1))[order],
              np.transpose(CX[s1], (0, 2, 1))[order],
              np.transpose(CXC[s1], (0, 2, 1))[order])
    s3 = slice(n * m, total)
    R3 = rows(CX[s3], XCt[s3], CXC[s3])
    r = 2 * n * m + m * m
    H = np.concatenate([-R1, -R2, R3], axis=0).T        # (r, r): H[row, col]
    if np.max(np.abs(H.imag)) <= 1e-9 * max(float(np.max(np.abs(H.real))), 1e-300):
        H = H.real  # real up to the Schur form's rounding (P is real)
    q = 2 * n * m
    mm = m * m
    Mbig = np.zeros((r + mm, r + mm), dtype=H.dtype)
    Mbig[:q, :r] = H[:q]
    Mbig[q:r, r:] = np.eye(mm)
    Mbig[r:, :r] = -H[q:]
    mu = np.linalg.eigvals(Mbig)
    mu = mu[np.abs(mu) > 0]
    with np.errstate(all="ignore"):
        rho = -1.0 / mu
    real = rho[np.abs(rho.imag) <= _REAL_RTOL * np.maximum(1.0, np.abs(rho))].real
    g = g0 + real
    cands = sorted({float(x) for x in g if lo < x and (x < hi or math.isinf(hi))})
    return cands, dict(g0=float(g0), separation=sep, stein_residual=rel,
                       size=int(r + mm))
