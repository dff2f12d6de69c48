r"""Certified positive realness of a discrete-time port (issue 13).

For a stable port ``Y(z) = C (zI - A)^{-1} B + D`` (``N`` inputs, ``N``
outputs) and an operator damping ``b``, the circle condition of
:mod:`analysis.passivity` is the Popov function

.. math::

    \Phi_b(\theta) = \operatorname{He} Y(e^{j\theta})
        + b\, Y(e^{j\theta})^H Y(e^{j\theta}) \succeq 0
    \qquad \text{for all } \theta \in [0, \pi].

This module decides it without sampling, and gives the smallest such ``b``
(the *damping margin*) as a bracket.

Exact crossings (:func:`circle_test`)
-------------------------------------
``Phi_b`` is the quadratic form ``[x; u]^H Pi_b [x; u]`` on the unit
circle, ``x = (zI - A)^{-1} B u`` and ``Pi_b = [[b C'C, C'/2 + b C'D],
[., He D + b D'D]]``.  ``det Phi_b(z) = 0`` exactly at the finite
generalised eigenvalues of the (symplectic) pencil

.. math::

    z \begin{bmatrix} I & 0 & 0\\ Q & A' & S\\ 0 & 0 & 0 \end{bmatrix}
    - \begin{bmatrix} A & 0 & B\\ 0 & I & 0\\ -S' & -B' & -R \end{bmatrix},
    \qquad \Pi_b = \begin{bmatrix} Q & S\\ S' & R \end{bmatrix}

(the discrete-time Hamiltonian test of passivity; e.g. Grivet-Talocia and
Gustavsen, *Passive Macromodeling*, Wiley 2016, ch. 9; the continuous-time
original is Boyd, Balakrishnan and Kabamba, *Math. Control Signals Systems*
2, 1989).  Between two consecutive unit-circle eigenvalues no eigenvalue of
``Phi_b`` changes sign, so ``Phi_b >= 0`` everywhere iff it holds at one
point of every segment: the test evaluates ``lambda_min Phi_b`` at the
midpoints and at ``0`` and ``pi``.  Eigenvalues within ``UNIT_TOL`` of the
circle (relative) count as crossings: counting too many only adds segments,
and a tangency, which rounding moves off the circle, changes no sign.
Hidden modes are removed first (:func:`_minimal`).

The DC zero
-----------
A velocity port of a position held by a spring has ``Y(1) v = 0`` and
``v' Y(1) = 0`` (``v = 1/sqrt(N)`` for the lifted camera port: a constant
force gives no steady velocity), so ``Phi_b(0) v = 0`` for every ``b``: a
double zero of ``det Phi_b`` at ``z = 1``.  The crossing pair that decides
the damping margin can merge with it (the lifted path port's margin is the
limit ``theta -> 0``), where the pencil's eigenvalues are accurate only to
``eps^(1/4)`` and the inverse-based margin ``-lambda_min He Y^{-1}`` is not
defined.  The zero is removed exactly: with ``V = [V_0, V_p]`` (``V_0`` the
common null space) and ``Delta = diag(I/(z - 1), I)``,

.. math::

    \tilde\Phi_b = \Delta^H V' \Phi_b V \Delta
        = \operatorname{He} X(e^{j\theta}) + b\, W^H W,

``W = Y V Delta`` and ``X = Delta^~ V' Y V Delta`` less its lossless part
``-Y_1 z/(z - 1)`` (``Y_1 = -V_0' C (I - A)^{-2} B V_0``, whose Hermitian
part on the circle is the constant ``-Y_1/2`` when ``Y_1`` is symmetric).
``X`` and ``W`` have realisations on the same ``A`` (:func:`_deflate`), so
the pencil test applies to ``tilde Phi_b`` with no forced zero, and
``tilde Phi_b(0)`` is the limit of the congruent form at DC.  ``Phi_b >= 0``
iff ``tilde Phi_b >= 0`` (congruence for ``theta != 0``, continuity at 0).

KYP lemma (:func:`kyp_damping_margin`)
--------------------------------------
By the Kalman-Yakubovich-Popov lemma (Rantzer, *Syst. Control Lett.* 28,
1996, non-strict form: ``(A, B)`` controllable, no eigenvalue of ``A`` on
the circle) ``Phi_b >= 0`` on the circle iff some symmetric ``P`` has
``Pi_b - [[A'PA - P, A'PB], [B'PA, B'PB]] >= 0``; ``Pi_b`` is affine in
``b``, so the smallest ``b`` is one semidefinite program (cvxpy, Clarabel).
It is a cross-check of the pencil (solver accuracy ~1e-8), not the proof.

Tolerances
----------
``lambda_min >= -LAMBDA_TOL * scale`` counts as ``>= 0`` (``scale``: the
largest ``||He X|| + |b| ||W||^2`` at the evaluated points); the rounding of
the eigenvalue problems is the only other approximation (no interval
arithmetic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CircleTest", "circle_test", "damping_margin", "kyp_damping_margin",
           "popov_matrix"]

#: ``lambda_min >= -LAMBDA_TOL * scale`` counts as non-negative.
LAMBDA_TOL = 1e-10

#: A pencil eigenvalue ``z`` with ``||z| - 1| <= UNIT_TOL max(1, |z|)``
#: counts as a crossing of the unit circle (generous: an extra boundary only
#: adds a segment, while a crossing that rounding pushes off the circle and
#: is missed could hide a narrow failing band between two midpoints).
UNIT_TOL = 1e-4

#: Rank tolerance of the hidden-mode and DC-zero tests (relative).
RANK_TOL = 1e-9


@dataclass(frozen=True)
class CircleTest:
    """Result of :func:`circle_test`.

    Attributes
    ----------
    holds : bool
        ``Phi_b >= 0`` on the whole circle (to ``LAMBDA_TOL``).
    min_value : float
        Smallest ``lambda_min`` found (at midpoints, 0 and pi), in units of
        ``scale``.
    witness : float or None
        An angle (rad, lifted) where ``lambda_min < -LAMBDA_TOL scale``: a
        frequency at which the condition fails (None when it holds).
    crossings : ndarray
        Angles in ``[0, pi]`` of the unit-circle pencil eigenvalues.
    deflated : int
        Dimension of the DC zero removed (0: none).
    scale : float
    method : str
    """

    holds: bool
    min_value: float
    witness: float | None
    crossings: np.ndarray
    deflated: int
    scale: float
    method: str = "symplectic pencil"


# --------------------------------------------------------------------------
# realisations
# --------------------------------------------------------------------------
def _minimal(A, B, C):
    """Controllable and observable part of ``(A, B, C)`` (orthogonal
    projections onto the Krylov subspaces; ``n`` is small here)."""
    n = A.shape[0]
    if n == 0:
        return A, B, C
    scale = max(1.0, float(np.linalg.norm(A, 2)))

    def basis(M, X):  # orthonormal basis of span[X, M X, ..., M^(n-1) X]
        K = [X]
        for _ in range(n - 1):
            K.append(M @ K[-1])
        K = np.hstack(K)
        if not K.size:
            return np.zeros((n, 0))
        u, s, _ = np.linalg.svd(K, full_matrices=False)
        ref = max(float(s[0]) if s.size else 0.0, 1e-300)
        r = int(np.sum(s > RANK_TOL * ref * scale))
        return u[:, :r]

    U = basis(A, B)
    A, B, C = U.T @ A @ U, U.T @ B, C @ U
    n = A.shape[0]
    if n == 0:
        return A, B, C
    V = basis(A.T, C.T)
    return V.T @ A @ V, V.T @ B, C @ V


def _response(A, B, C, D, theta):
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D, theta.shape + D.shape).astype(complex)
    zI = np.exp(1j * theta)[:, None, None] * np.eye(n)
    X = np.linalg.solve(zI - A, np.broadcast_to(B, theta.shape + B.shape))
    return C @ X + D


class _Popov:
    """``Phi_b`` (or its DC-deflated form) as ``He X + b W^H W`` with
    ``X = (A, Bt, Cx, Dx)`` and ``W = (A, Bt, Cw, Dw)``."""

    def __init__(self, A, B, C, D):
        A, B, C = _minimal(np.asarray(A, float), np.asarray(B, float),
                           np.asarray(C, float))
        D = np.asarray(D, float)
        self.A, self.N = A, D.shape[0]
        self.Bt, self.Cx, self.Dx, self.Cw, self.Dw = B, C, D, C, D
        self.k = 0
        self.V = np.eye(self.N)
        #: a pole at z = 1 (e.g. a pure mass): Phi is not defined at theta = 0
        self.dc_pole = bool(A.size and np.min(np.abs(np.linalg.eigvals(A) - 1.0)) <= 1e-9)
        self._deflate(B, C, D)

    def _deflate(self, B, C, D):
        A, N = self.A, self.N
        n = A.shape[0]
        if self.dc_pole:
            return  # a pole at DC: nothing to deflate (Y(1) undefined)
        K = np.linalg.inv(np.eye(n) - A) if n else np.zeros((0, 0))
        Y1 = D + C @ K @ B
        ref = max(float(np.linalg.norm(D, 2)),
                  float(np.max(np.linalg.norm(_response(A, B, C, D, [0.3, 1.5, 3.0]),
                                              2, axis=(1, 2)))), 1e-300)
        u, s, vt = np.linalg.svd(Y1)
        k = int(np.sum(s <= RANK_TOL * ref))
        if k == 0:
            return
        V0, U0 = vt[-k:].T, u[:, -k:]
        if np.linalg.norm(U0 @ U0.T - V0 @ V0.T, 2) > 1e-6:
            return  # left and right null spaces differ: Phi(1) indefinite
        Y1s = -V0.T @ C @ K @ K @ B @ V0
        if np.linalg.norm(Y1s - Y1s.T) > 1e-8 * max(np.linalg.norm(Y1s), 1e-300):
            return  # a non-symmetric residue: no lossless part to remove
        # orthonormal complement
        q, _ = np.linalg.qr(np.hstack([V0, np.eye(N)]))
        Vp = q[:, k:N]
        Bv = -K @ B @ V0
        self.Bt = np.hstack([Bv, B @ Vp])
        self.Cx = np.vstack([V0.T @ C @ A @ K, Vp.T @ C])
        Dx = np.zeros((N, N))
        Dx[:k, :k] = 0.5 * (Y1s + Y1s.T) / 2.0
        Dx[:k, k:] = V0.T @ C @ K @ B @ Vp
        Dx[k:, k:] = Vp.T @ D @ Vp
        self.Dx = Dx
        self.Cw = C
        Dw = np.zeros((N, N))
        Dw[:, k:] = D @ Vp
        self.Dw = Dw
        self.k = k
        self.V = np.hstack([V0, Vp])

    def parts(self, theta):
        """``(He X, W^H W)`` at the angles, each ``(len, N, N)``."""
        X = _response(self.A, self.Bt, self.Cx, self.Dx, theta)
        W = _response(self.A, self.Bt, self.Cw, self.Dw, theta)
        Wh = np.conj(np.swapaxes(W, -1, -2))
        return 0.5 * (X + np.conj(np.swapaxes(X, -1, -2))), Wh @ W

    def pi_matrix(self, b):
        """``Pi_b`` of the realisation (``(n + N)`` square)."""
        Cx, Dx, Cw, Dw = self.Cx, self.Dx, self.Cw, self.Dw
        Q = b * Cw.T @ Cw
        S = 0.5 * Cx.T + b * Cw.T @ Dw
        R = 0.5 * (Dx + Dx.T) + b * Dw.T @ Dw
        return np.block([[Q, S], [S.T, R]])

    def scaled(self, b):
        """``(A, B, Pi_b)`` in the state coordinates ``S x``, ``S`` diagonal
        with ``||B_i|| s_i = ||C^i|| / s_i`` (a congruence of ``Pi_b``: no
        eigenvalue of the pencil and no sign of ``Phi`` changes; the QZ and
        SDP tolerances become relative)."""
        A, B = self.A, self.Bt
        n, m = B.shape
        Pi = self.pi_matrix(b)
        if n:
            rb = np.linalg.norm(B, axis=1)
            cc = np.linalg.norm(self.Cx, axis=0) + np.linalg.norm(self.Cw, axis=0)
            ok = (rb > 0) & (cc > 0)
            sx = np.ones(n)
            sx[ok] = np.sqrt(cc[ok] / rb[ok])
            A = A * sx[:, None] / sx[None, :]
            B = B * sx[:, None]
            Tm = np.concatenate([1.0 / sx, np.ones(m)])
            Pi = Pi * Tm[:, None] * Tm[None, :]
        return A, B, Pi

    def crossings(self, b):
        """Angles in ``[0, pi]`` of the unit-circle pencil eigenvalues, or
        None when the pencil is singular."""
        from scipy.linalg import eig

        A, B, Pi = self.scaled(b)
        n, m = B.shape
        Pi = Pi / max(float(np.linalg.norm(Pi, 2)), 1e-300)
        Q, S, R = Pi[:n, :n], Pi[:n, n:], Pi[n:, n:]
        Z = np.zeros
        E = np.block([[np.eye(n), Z((n, n)), Z((n, m))],
                      [Q, A.T, S],
                      [Z((m, n)), Z((m, n)), Z((m, m))]])
        F = np.block([[A, Z((n, n)), B],
                      [Z((n, n)), np.eye(n), Z((n, m))],
                      [-S.T, -B.T, -R]])
        if F.size == 0:
            return np.zeros(0)
        al, be = eig(F, E, right=False, homogeneous_eigvals=True)
        na, nb = np.abs(al), np.abs(be)
        if np.any((na <= 1e-11 * np.linalg.norm(F, 2)) & (nb <= 1e-11 * np.linalg.norm(E, 2))):
            return None  # a (numerically) singular pencil
        unit = np.abs(na - nb) <= UNIT_TOL * np.maximum(na, nb)
        return np.sort(np.abs(np.angle(al[unit] * np.conj(be[unit]))))


def _lam_min(popov, b, theta):
    He, G = popov.parts(theta)
    M = He + b * G
    lam = np.linalg.eigvalsh(M)[:, 0]
    scale = np.linalg.norm(He, 2, axis=(1, 2)) + abs(b) * np.linalg.norm(G, 2, axis=(1, 2))
    return lam, scale


def _test(popov, b, extra_scale=0.0):
    cr = popov.crossings(b)
    if cr is None:
        return None
    pts = np.unique(np.concatenate([[0.0, math.pi], cr]))
    mids = 0.5 * (pts[1:] + pts[:-1])
    theta = np.concatenate([[0.0, math.pi], mids])
    if popov.dc_pole:
        theta = theta[theta > 0]  # Phi undefined at 0
    lam, sc = _lam_min(popov, b, theta)
    scale = max(float(np.max(sc)), extra_scale, 1e-300)
    i = int(np.argmin(lam))
    holds = bool(lam[i] >= -LAMBDA_TOL * scale)
    return CircleTest(holds=holds, min_value=float(lam[i] / scale),
                      witness=None if holds else float(theta[i]), crossings=cr,
                      deflated=popov.k, scale=scale)


def circle_test(A, B, C, D, b=0.0):
    """Decide ``He Y + b Y^H Y >= 0`` on the unit circle (module docstring).

    Parameters
    ----------
    A, B, C, D : array_like
        The port, ``(n, n)``, ``(n, N)``, ``(N, n)``, ``(N, N)``.
    b : float
        Operator damping (force per velocity).

    Returns
    -------
    CircleTest or None
        None when the pencil is singular (no decision).

    Examples
    --------
    >>> r = circle_test([[0.5]], [[1.0]], [[1.0]], [[1.0]])  # 1 + 1/(z - 0.5)
    >>> r.holds, r.deflated
    (True, 0)
    """
    return _test(_Popov(A, B, C, D), float(b))


def popov_matrix(A, B, C, D, b, theta):
    """``Phi_b(theta)`` itself (``(len, N, N)``; for checks)."""
    Y = _response(np.asarray(A, float), np.asarray(B, float), np.asarray(C, float),
                  np.asarray(D, float), theta)
    Yh = np.conj(np.swapaxes(Y, -1, -2))
    return 0.5 * (Y + Yh) + b * (Yh @ Y)


def _need(popov, theta):
    """Smallest ``b`` with ``tilde Phi_b(theta) >= 0`` per angle (-inf/inf
    where ``W`` is singular; nan where undecided)."""
    from scipy.linalg import eigh

    He, G = popov.parts(theta)
    out = np.full(len(theta), np.nan)
    for i in range(len(theta)):
        g = G[i]
        gn = float(np.linalg.norm(g, 2))
        if gn == 0.0:
            out[i] = -math.inf if np.linalg.eigvalsh(He[i])[0] >= 0 else math.inf
            continue
        try:
            w = eigh(-He[i], g + 1e-14 * gn * np.eye(g.shape[0]), eigvals_only=True)
        except np.linalg.LinAlgError:
            continue
        out[i] = float(w[-1])
    return out


def damping_margin(A, B, C, D, *, rtol=1e-10, n_start=257):
    """Smallest ``b`` with ``He Y + b Y^H Y >= 0`` on the circle.

    Level iteration (as Boyd-Balakrishnan for the H-infinity norm): ``lo``
    is the largest pointwise need ``b(theta)`` found (a lower bound: at that
    angle any smaller ``b`` fails); :func:`circle_test` at ``lo + tol``
    either proves the bound or returns the segments where it fails, whose
    needs raise ``lo``.

    Parameters
    ----------
    A, B, C, D : array_like
    rtol : float
        Bracket width ``hi - lo <= rtol max(|lo|, 1/||Y||)``.
    n_start : int
        Angles of the starting lower bound.

    Returns
    -------
    (float, float, CircleTest) or None
        ``(lo, hi, test at hi)``: the margin is in ``[lo, hi]``, the
        condition is proved at ``hi``; None when undecided (singular
        pencil, or no finite margin).
    """
    from scipy.optimize import minimize_scalar

    popov = _Popov(A, B, C, D)
    theta = math.pi * np.arange(n_start) / (n_start - 1)
    if popov.dc_pole:
        theta = theta[1:]
    need = _need(popov, theta)
    fin = need[np.isfinite(need)]
    if np.any(need == math.inf) or not fin.size:
        return None
    lo = float(np.max(fin))
    He, G = popov.parts(theta[::16])
    s0 = 1.0 / max(float(np.max(np.linalg.norm(G, 2, axis=(1, 2)))) ** 0.5, 1e-300)

    def need_at(t):
        if popov.dc_pole and t <= 0.0:
            return -math.inf
        v = _need(popov, np.array([t]))[0]
        return v if np.isfinite(v) else -math.inf

    for _ in range(100):
        for widen in (1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6):
            # a pencil singular at lo + tol: Phi_b nearly vanishes there
            # (e.g. a first-order port with a constant need, Phi_b = (b - b*)
            # W^H W); a wider bracket is decided
            hi = lo + widen * rtol * max(abs(lo), s0)
            r = _test(popov, hi)
            if r is not None:
                break
        else:
            return None
        if r.holds:
            return lo, hi, r
        # raise lo inside the failing segments
        pts = np.unique(np.concatenate([[0.0, math.pi], r.crossings]))
        mids = 0.5 * (pts[1:] + pts[:-1])
        lam, _ = _lam_min(popov, hi, mids)
        new = [lo]
        for j in np.nonzero(lam < 0)[0]:
            a, c = pts[j], pts[j + 1]
            new.append(need_at(mids[j]))
            if c - a > 1e-14:
                res = minimize_scalar(lambda t: -need_at(t), bounds=(a, c), method="bounded",
                                      options={"xatol": 1e-13})
                new.append(-float(res.fun))
            new.append(need_at(a))
            new.append(need_at(c))
        if r.witness is not None:
            new.append(need_at(r.witness))
        nlo = max(new)
        if not nlo > lo:  # no progress: the failure is within rounding
            return None
        lo = nlo
    return None


def kyp_damping_margin(A, B, C, D, *, solver="CLARABEL"):
    """Smallest ``b`` of the KYP LMI (cross-check of :func:`damping_margin`).

    Minimises ``b`` subject to ``Pi_b - [[A'PA - P, A'PB], [B'PA, B'PB]]
    >= 0`` over symmetric ``P`` (the DC-deflated realisation when the port
    has a DC zero), then checks the LMI at the solver's point with numpy.

    Returns
    -------
    dict
        ``b`` (float or None), ``status`` (the solver's), ``residual``
        (``lambda_min`` of the LMI at the point over its norm; >= -1e-7 is
        accepted), ``solver``, ``deflated``.
    """
    import cvxpy as cp  # lazy: 0.7 s import

    popov = _Popov(A, B, C, D)
    A_, B_, Pi0 = popov.scaled(0.0)
    Pi1 = popov.scaled(1.0)[2] - Pi0
    n, m = B_.shape
    h = max(float(np.linalg.norm(Pi0, 2)), 1e-300)
    s0 = h / max(float(np.linalg.norm(Pi1, 2)), 1e-300)  # b in units of s0
    beta = cp.Variable()
    M = Pi0 / h + beta * (Pi1 * s0 / h)
    AB = np.hstack([A_, B_])
    E0 = np.vstack([np.eye(n), np.zeros((m, n))])
    if n:
        P = cp.Variable((n, n), symmetric=True)
        L = M - (AB.T @ P @ AB - E0 @ P @ E0.T)
    else:
        L = M
    prob = cp.Problem(cp.Minimize(beta), [0.5 * (L + L.T) >> 0])
    out = dict(b=None, status=None, residual=None, solver=solver, deflated=popov.k)
    try:
        prob.solve(solver=solver)
    except cp.SolverError as exc:
        out["status"] = f"SolverError: {exc}"
        return out
    out["status"] = str(prob.status)
    if beta.value is None:
        return out
    bval = float(beta.value) * s0
    Lv = popov.scaled(bval)[2] / h
    if n:
        Pv = 0.5 * (P.value + P.value.T)
        Lv = Lv - (AB.T @ Pv @ AB - E0 @ Pv @ E0.T)
    Lv = 0.5 * (Lv + Lv.T)
    res = float(np.linalg.eigvalsh(Lv)[0] / max(np.linalg.norm(Lv, 2), 1e-300))
    out.update(b=bval, residual=res)
    return out
