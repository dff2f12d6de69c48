"""The numpy check of a (poly-)quadratic Lyapunov certificate, and its results.

:func:`check_lyapunov` (``eigvalsh(P_i) > 0`` and the Lyapunov differences
negative definite beyond a floating-point allowance: section "Strictness
and normalisation" of :mod:`analysis.lmi`), :class:`LyapunovCheck` and the
certificate :class:`LyapunovCertificate`.  No solver here: every
certificate the SDPs return goes through this check.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

__all__ = ["LyapunovCheck", "LyapunovCertificate", "check_lyapunov"]


_EPS = np.finfo(float).eps


#: Factor of the floating-point allowance of :func:`check_lyapunov`.
_FP_FACTOR = 64.0

_STATUSES = ("certified", "infeasible", "unverified")


@dataclass(frozen=True)
class LyapunovCheck:
    """Numpy check of a (poly-)quadratic Lyapunov certificate.

    Attributes
    ----------
    ok : bool
        True when every ``P_i`` is positive definite and every Lyapunov
        difference ``A_i' P_j A_i - P_i`` is negative definite, both beyond
        the floating-point allowance.
    min_eig_p : float
        Smallest eigenvalue of the ``P_i`` divided by the largest
        (``1 / cond``; > 0 for a valid certificate).
    max_eig_lyapunov : float
        Largest eigenvalue of the Lyapunov differences (plus the
        perturbation terms, see :func:`check_lyapunov`) divided by the
        largest eigenvalue of the ``P_i`` (< 0 for a valid certificate).
    contraction : float
        ``max ||R_j A_i R_i^{-1}||_2`` with ``P_i = R_i' R_i``: the Lyapunov
        function ``sqrt(x' P x)`` shrinks at least by this factor per step
        (an upper bound on the decay rate of every trajectory in the
        certified class; nan if a ``P_i`` is not positive definite).
    allowance : float
        Largest floating-point allowance used, relative to ``max ||P_i||``.
    perturbation : float
        Spectral-norm bound ``eps`` of an additive perturbation of the
        matrices that the check covers (0: the polytope itself).
    """

    ok: bool
    min_eig_p: float
    max_eig_lyapunov: float
    contraction: float
    allowance: float
    perturbation: float = 0.0
    #: Entrywise relative allowance of the vertex matrices covered by the
    #: rigorous part of the check (:data:`analysis.matrix_verdict.MATRIX_ETA`;
    #: :func:`check_lyapunov`).
    eta: float = 0.0


@dataclass(frozen=True)
class LyapunovCertificate:
    """Result of :func:`common_lyapunov` or :func:`poly_lyapunov`.

    Attributes
    ----------
    status : {"certified", "infeasible", "unverified"}
        See the module docstring; only ``"certified"`` means stable.
    formulation : {"common", "poly"}
        Common quadratic or poly-quadratic (Daafouz-Bernussou) function.
    P : numpy.ndarray or None
        ``(n, n)`` for ``"common"``, ``(V, n, n)`` (one per vertex) for
        ``"poly"``; the solver's point (symmetrised), None without one.
    check : LyapunovCheck or None
        The numpy check of ``P`` (None without a point).
    solver : str
        Solver name, or ``"none"`` when the eigenvalue pre-check decided.
    solver_status : str
        The solver's status string, the error message, or the reason.
    margin : float
        The required strictness at unit total trace (see the module
        docstring).
    n_vertices : int
        Number of vertex matrices.
    vertex_spectral_radius : float
        Largest spectral radius among the vertices (a lower bound on any
        certified contraction).
    """

    status: str
    formulation: str
    P: np.ndarray | None
    check: LyapunovCheck | None
    solver: str
    solver_status: str
    margin: float
    n_vertices: int
    vertex_spectral_radius: float

    @property
    def certified(self):
        """True only for a verified certificate."""
        return self.status == "certified"

    @property
    def contraction(self):
        """Verified per-step contraction factor (nan if unchecked)."""
        return math.nan if self.check is None else self.check.contraction


def _as_vertices(vertices):
    """Vertex matrices as a float array (V, n, n)."""
    try:
        arr = np.asarray(
            [np.asarray(a, dtype=float) for a in vertices]
            if not isinstance(vertices, np.ndarray) else vertices,
            dtype=float,
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"vertices must be a sequence of square real matrices; got "
            f"{vertices!r}"
        ) from exc
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[0] == 0 or arr.shape[1] != arr.shape[2] \
            or arr.shape[1] == 0:
        raise ValueError(
            f"vertices must have shape (V, n, n) with V, n >= 1; got shape "
            f"{arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("vertices contain NaN or inf")
    return arr


def _check_margin(margin):
    if isinstance(margin, bool) or not isinstance(margin, numbers.Real) \
            or not (0.0 < float(margin) < 1.0):
        raise ValueError(f"margin={margin!r} is outside (0, 1)")
    return float(margin)


def _spectral_radius(A):
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _lyapunov_proved(A, Pa, Pb, eta, eps_p=0.0):
    """Rigorous: ``Pa - A'^T Pb A' > 0`` for every ``A'`` with ``|A' - A|
    <= eta |A|`` entrywise, and for ``A' + E`` with ``||E||_2 <= eps_p``
    too; and ``Pa > 0``.

    ``A`` is ``(k, n)`` (a phase may change the state size), ``Pa`` ``(n,
    n)``, ``Pb`` ``(k, k)``, symmetric floating point.  The bound of
    :mod:`analysis.matrix_verdict` (items 1-3 of its notes: Higham's
    product bound for ``fl(Pa - A^T fl(Pb A))``, the allowance ``eta (2 +
    eta) |A|^T |Pb| |A|``, Rump's shifted Cholesky test) with two matrices
    ``Pa``, ``Pb`` and a rectangular ``A``; ``E`` adds ``2 eps_p ||Pb||_F
    (1 + eta) ||A||_F + eps_p^2 ||Pb||_F`` to the error bound (``||.||_2 <=
    ||.||_F``)."""
    from analysis.matrix_verdict import _TINY, _gamma, _pd_margin, _up

    A = np.asarray(A, dtype=float)
    k, n = A.shape
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(Pa)) and np.all(np.isfinite(Pb))):
        return False
    with np.errstate(all="ignore"):
        B = Pb @ A
        Mt = Pa - A.T @ B
        aA = np.abs(A)
        R = (_gamma(1) * np.abs(Mt) + _gamma(k) * (aA.T @ np.abs(B))
             + (_gamma(k) + eta * (2.0 + eta)) * (aA.T @ (np.abs(Pb) @ aA)))
        amax = float(np.max(aA)) if aA.size else 0.0
        R = _up(R, 2 * k + 3) + 3 * max(k, n) * _TINY * (1.0 + k * amax)
        Rs = np.maximum(R, R.T)
        e = float(_up(np.max(np.sum(Rs, axis=1)), n))
        if eps_p:
            nb = float(_up(np.sqrt(np.sum(Pb * Pb)), 2 * k * k))
            na = float(_up(np.sqrt(np.sum(A * A)), 2 * k * n)) * (1.0 + eta)
            e = float(_up(e + 2.0 * eps_p * nb * na + eps_p * eps_p * nb, 8))
        if not math.isfinite(e):
            return False
        S = np.tril(Mt) + np.tril(Mt, -1).T
        idx = np.arange(n)
        a = _gamma(n + 1) / (1.0 - _gamma(n + 1))
        dS = np.abs(S[idx, idx])
        loss = a * float(np.sum(dS)) + _gamma(1) * float(np.max(dS))
        # the shift: halfway from the error bound plus the Cholesky's loss to
        # the estimated smallest eigenvalue (a choice: mu > e is what proves)
        lam = float(np.linalg.eigvalsh(S)[0])
        c = 0.5 * (e + loss + lam) if lam > e + loss else 1.0625 * (e + loss)
        c += 4 * n * n * _TINY
        if not float(_pd_margin(S[None], np.array([c]))[0]) > e:
            return False
        dP = np.abs(Pa[idx, idx])
        cp = 1.0625 * (a * float(np.sum(dP)) + _gamma(1) * float(np.max(dP))) + 4 * n * n * _TINY
        return bool(float(_pd_margin(np.asarray(Pa, float)[None], np.array([cp]))[0]) > 0.0)


def _triples(n_vertices, formulation):
    """(vertex i, P index from, P index to) for each Lyapunov difference."""
    if formulation == "common":
        return [(i, 0, 0) for i in range(n_vertices)]
    return [(i, i, j) for i in range(n_vertices) for j in range(n_vertices)]


def check_lyapunov(vertices, P, *, perturbation=0.0, eta=None):
    """Check a Lyapunov certificate of a polytope with numpy.

    Parameters
    ----------
    vertices : sequence of (n, n) array_like
        Vertex matrices ``A_i`` (discrete time).
    P : (n, n) or (V, n, n) array_like
        One matrix (common quadratic function) or one per vertex
        (poly-quadratic: the differences ``A_i' P_j A_i - P_i`` of all
        pairs are checked).  Symmetrised before the check.
    perturbation : float, optional
        ``eps >= 0``: also cover every ``A_i + E`` with ``||E||_2 <= eps``
        (hence, by convexity, the polytope plus the ``eps`` ball), by
        requiring ``lambda_max(A_i' P_j A_i - P_i) + 2 eps ||P_j A_i||_2
        + eps^2 ||P_j||_2 < 0`` beyond the rounding allowance.
    eta : float, optional
        Entrywise relative allowance of the vertex matrices (default
        :data:`analysis.matrix_verdict.MATRIX_ETA`, ``1e-11``: their own
        construction, which is not bounded).

    Notes
    -----
    Two tests, both required.  The estimate: ``eigvalsh`` of the
    symmetrised differences below ``-64 n eps (||A_i||^2 ||P_j|| +
    ||P_i||)`` (and of ``P_i`` above ``64 n eps ||P_i||``), with the
    contraction below 1.  The proof (audit10: the estimate's allowance is
    not a bound of the products' rounding, which Higham's bound puts at
    ``gamma_n |A|^T |P| |A|``, up to ``n^1.5`` times larger in norm, nor of
    the vertices' construction): ``P_i - A'^T P_j A'`` positive definite
    for every ``A'`` with ``|A' - A_i| <= eta |A_i|`` entrywise (and every
    ``A' + E``, ``||E||_2 <= eps``), and ``P_i`` positive definite, by the
    rounding bounds and Rump's shifted Cholesky test of
    :mod:`analysis.matrix_verdict` (items 1-3 of its notes).

    Returns
    -------
    LyapunovCheck
        ``ok`` and the measured figures.

    Raises
    ------
    ValueError
        For shapes that do not match.

    Examples
    --------
    >>> import numpy as np
    >>> check_lyapunov([np.diag([0.5, -0.5])], np.eye(2)).ok
    True
    >>> check_lyapunov([np.array([[0.5, 4.0], [0.0, 0.5]])], np.eye(2)).ok
    False
    """
    A = _as_vertices(vertices)
    V, n, _ = A.shape
    if eta is None:
        from analysis.matrix_verdict import MATRIX_ETA as eta
    try:
        eta_f = float(eta)
    except (TypeError, ValueError):
        raise ValueError(f"eta={eta!r} is not a number in [0, 1)") from None
    if not (0.0 <= eta_f < 1.0):
        raise ValueError(f"eta={eta_f!r} is outside [0, 1)")
    eta = eta_f
    eps_p = float(perturbation)
    if not (eps_p >= 0.0 and math.isfinite(eps_p)):
        raise ValueError(f"perturbation={perturbation!r} is outside [0, inf)")
    Parr = np.asarray(P, dtype=float)
    if Parr.shape == (n, n):
        formulation, Ps = "common", Parr[None]
    elif Parr.shape == (V, n, n):
        formulation, Ps = "poly", Parr
    else:
        raise ValueError(
            f"P has shape {Parr.shape}; expected ({n}, {n}) or ({V}, {n}, {n})"
        )
    if not np.all(np.isfinite(Ps)):
        return LyapunovCheck(False, math.nan, math.nan, math.nan, math.nan,
                             eps_p)
    Ps = 0.5 * (Ps + np.swapaxes(Ps, -1, -2))
    eig_p = np.linalg.eigvalsh(Ps)  # (V', n) ascending
    norm_p = np.max(np.abs(eig_p), axis=1)
    p_scale = float(np.max(norm_p))
    if p_scale == 0.0:
        return LyapunovCheck(False, 0.0, math.nan, math.nan, math.nan, eps_p)
    fp = _FP_FACTOR * n * _EPS
    ok = bool(np.all(eig_p[:, 0] > fp * norm_p))
    norm_a = np.linalg.norm(A, 2, axis=(1, 2))
    worst, allowance = -math.inf, 0.0
    for i, p_from, p_to in _triples(V, formulation):
        M = A[i].T @ Ps[p_to] @ A[i] - Ps[p_from]
        M = 0.5 * (M + M.T)
        lam = float(np.linalg.eigvalsh(M)[-1])
        if eps_p:
            lam += (2.0 * eps_p * np.linalg.norm(Ps[p_to] @ A[i], 2)
                    + eps_p ** 2 * norm_p[p_to])
        slack = fp * (norm_a[i] ** 2 * norm_p[p_to] + norm_p[p_from])
        ok = ok and lam < -slack and _lyapunov_proved(A[i], Ps[p_from], Ps[p_to], eta, eps_p)
        worst = max(worst, lam / p_scale)
        allowance = max(allowance, slack / p_scale)
    contraction = math.nan
    if np.all(eig_p[:, 0] > 0):
        try:
            R = np.swapaxes(np.linalg.cholesky(Ps), -1, -2)  # P = R' R
            contraction = max(
                float(np.linalg.norm(
                    R[p_to] @ A[i] @ np.linalg.inv(R[p_from]), 2))
                for i, p_from, p_to in _triples(V, formulation)
            )
        except np.linalg.LinAlgError:
            contraction = math.nan
    ok = ok and contraction < 1.0
    return LyapunovCheck(
        ok=bool(ok),
        min_eig_p=float(np.min(eig_p[:, 0]) / p_scale),
        max_eig_lyapunov=float(worst),
        contraction=float(contraction),
        allowance=float(allowance),
        perturbation=eps_p,
        eta=eta,
    )
