r"""Periodic Lyapunov certificates of a tick family.

:func:`check_periodic` (the numpy check) and :func:`periodic_lyapunov` (the
SDP, cvxpy lazy); described in :mod:`analysis.tickwise`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .lmi.check import _lyapunov_proved
from .matrix_verdict import MATRIX_ETA
from .tick_model import _EPS, _FP_FACTOR


@dataclass(frozen=True)
class PeriodicCheck:
    """Numpy check of a periodic Lyapunov certificate (:func:`check_periodic`).

    Attributes
    ----------
    ok : bool
        Every ``P`` positive definite and every Lyapunov difference negative
        definite, beyond the floating-point allowance, and proved so for
        every tick matrix within ``MATRIX_ETA`` (``1e-11``) of each vertex
        entrywise (:func:`analysis.lmi.check_lyapunov`'s notes).
    min_eig_p : float
        Smallest eigenvalue of the ``P`` over the largest.
    max_eig_lyapunov : float
        Largest eigenvalue of the differences over the largest ``P``
        eigenvalue (< 0 for a certificate).
    contraction : float
        ``max ||R_to A R_from^{-1}||_2`` (``P = R' R``): the per-tick factor
        by which ``sqrt(x' P x)`` shrinks at least, for every tick sequence
        of the family.
    allowance : float
        Largest rounding allowance used, relative to ``max ||P||``.
    """

    ok: bool
    min_eig_p: float
    max_eig_lyapunov: float
    contraction: float
    allowance: float


def _transitions(family_phases, formulation):
    """``(A, from, to)`` with P indices: phase (common) or (phase, vertex)."""
    N = len(family_phases)
    out = []
    for i, verts in enumerate(family_phases):
        nxt = (i + 1) % N
        for v, A in enumerate(verts):
            if formulation == "common":
                out.append((A, i, nxt))
            else:
                for w in range(family_phases[nxt].shape[0]):
                    out.append((A, (i, v), (nxt, w)))
    return out


def _p_keys(family_phases, formulation):
    if formulation == "common":
        return [(i, verts.shape[2]) for i, verts in enumerate(family_phases)]
    return [((i, v), verts.shape[2]) for i, verts in enumerate(family_phases)
            for v in range(verts.shape[0])]


def check_periodic(phases, P):
    """Check a periodic Lyapunov certificate with numpy.

    Parameters
    ----------
    phases : sequence of (V_i, n_{i+1}, n_i) arrays
        Vertex matrices per phase (:attr:`TickFamily.phases`).
    P : dict
        ``phase -> (n_i, n_i)`` (common) or ``(phase, vertex) -> (n_i, n_i)``
        (poly); symmetrised before the check.

    Returns
    -------
    PeriodicCheck
    """
    formulation = "common" if all(isinstance(k, (int, np.integer)) for k in P) else "poly"
    Ps = {k: 0.5 * (np.asarray(v, float) + np.asarray(v, float).T) for k, v in P.items()}
    if not all(np.all(np.isfinite(v)) for v in Ps.values()):
        return PeriodicCheck(False, math.nan, math.nan, math.nan, math.nan)
    eig = {k: np.linalg.eigvalsh(v) for k, v in Ps.items()}
    norm = {k: float(np.max(np.abs(e))) for k, e in eig.items()}
    scale = max(norm.values())
    if scale == 0.0:
        return PeriodicCheck(False, 0.0, math.nan, math.nan, math.nan)
    ok = True
    for k, e in eig.items():
        n = e.size
        ok = ok and bool(e[0] > _FP_FACTOR * n * _EPS * norm[k])
    worst, allowance, contraction = -math.inf, 0.0, -math.inf
    chol = {}
    pos = all(e[0] > 0 for e in eig.values())
    if pos:
        try:
            chol = {k: np.linalg.cholesky(v).T for k, v in Ps.items()}  # P = R' R
        except np.linalg.LinAlgError:
            pos = False
    for A, a, b in _transitions([np.asarray(p) for p in phases], formulation):
        M = A.T @ Ps[b] @ A - Ps[a]
        M = 0.5 * (M + M.T)
        lam = float(np.linalg.eigvalsh(M)[-1])
        n = max(A.shape)
        slack = _FP_FACTOR * n * _EPS * (np.linalg.norm(A, 2) ** 2 * norm[b] + norm[a])
        # and the proof (audit10): Ps[a] - A'^T Ps[b] A' > 0 for every A' within
        # MATRIX_ETA of A entrywise, Ps[a] > 0 (analysis.lmi.check_lyapunov's notes)
        ok = ok and lam < -slack and _lyapunov_proved(A, Ps[a], Ps[b], MATRIX_ETA)
        worst = max(worst, lam / scale)
        allowance = max(allowance, slack / scale)
        if pos:
            contraction = max(contraction, float(np.linalg.norm(
                chol[b] @ A @ np.linalg.inv(chol[a]), 2)))
    if not pos:
        contraction = math.nan
    ok = bool(ok and pos and contraction < 1.0)
    return PeriodicCheck(ok, float(min(e[0] for e in eig.values()) / scale),
                         float(worst), float(contraction), float(allowance))


#: Largest number of scalar SDP variables :func:`periodic_lyapunov` accepts by
#: default.  Measured with Clarabel (path/human, N = 10, one box parameter,
#: load 8-10 on 2 cores): 897 variables 7.5 s, 2 737 22 s, 4 032 67 s,
#: 5 577 107 s; the 47-state operator delay line needs 11 712 and did not
#: finish in 17 min.
MAX_SDP_VARIABLES = 6000


def periodic_lyapunov(phases, *, formulation="common", solver="CLARABEL",
                      margin=1e-7, solver_options=None,
                      max_variables=MAX_SDP_VARIABLES):
    """Periodic (poly-)quadratic Lyapunov function of a tick family (SDP).

    Parameters
    ----------
    phases : sequence of (V_i, n_{i+1}, n_i) arrays
        Vertex matrices per phase.
    formulation : {"common", "poly"}
        One ``P`` per phase, or one per phase and vertex (module docstring).
    solver, margin, solver_options
        As for :func:`analysis.lmi.common_lyapunov`.
    max_variables : int or None, optional
        Refuse (ValueError) an SDP with more scalar variables than this
        (default :data:`MAX_SDP_VARIABLES`; None: no limit).  The solve time
        grows about as the cube of the variable count.

    Returns
    -------
    analysis.lmi.LyapunovCertificate
        ``P`` a dict (see :func:`check_periodic`), ``check`` a
        :class:`PeriodicCheck`; ``vertex_spectral_radius`` the largest
        spectral radius of the frame products that take the same vertex at
        every phase (constant parameters; nan when the phases have different
        numbers of vertices, e.g. a parameter that enters one phase only).

    Examples
    --------
    Two phases of a scalar loop: ``0.5`` then ``1.5`` is stable over a
    period (0.75), though one phase expands:

    >>> import numpy as np
    >>> cert = periodic_lyapunov([np.array([[[0.5]]]), np.array([[[1.5]]])])
    >>> cert.status, cert.check.contraction < 1
    ('certified', True)
    """
    from .lmi import (LyapunovCertificate, _NORMALISATIONS, _check_margin,
                      _check_solver, _import_cvxpy)

    phases = [np.asarray(p, dtype=float) for p in phases]
    N = len(phases)
    if N == 0:
        raise ValueError("phases must hold at least one phase")
    for i, p in enumerate(phases):
        nxt = phases[(i + 1) % N]
        if p.ndim != 3 or p.shape[0] == 0 or p.shape[1] != nxt.shape[2]:
            raise ValueError(
                f"phase {i} has shape {p.shape}; expected (V, n_next, n) with n_next "
                f"the state size of phase {(i + 1) % N} ({nxt.shape[2]})")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"phase {i} contains NaN or inf")
    if formulation not in ("common", "poly"):
        raise ValueError(f"formulation={formulation!r} is not one of ('common', 'poly')")
    margin = _check_margin(margin)
    n_var = sum(n * (n + 1) // 2 for _, n in _p_keys(phases, formulation))
    if max_variables is not None and n_var > max_variables:
        sizes = sorted({p.shape[2] for p in phases})
        raise ValueError(
            f"time_variation='tick' needs {n_var} SDP variables ({len(phases)} "
            f"phases of {'/'.join(map(str, sizes))} states, formulation "
            f"{formulation!r}), above max_variables={max_variables} (allowed: "
            f"<= {max_variables}; the solve time grows as its cube). Use "
            f"time_variation='frame' (its result states the frame-wise "
            f"assumption), a shorter delay, or periodic_lyapunov(..., "
            f"max_variables=None)")
    V = sum(p.shape[0] for p in phases)
    # constant parameters: the same vertex at every phase (corner images of
    # one box share their index across phases)
    rho = math.nan  # not defined when the phases have different vertex counts
    if all(p.shape[0] == phases[0].shape[0] for p in phases):
        rho = 0.0
        for v in range(phases[0].shape[0]):
            M = phases[0][v]
            for i in range(1, N):
                M = phases[i][v] @ M
            rho = max(rho, float(np.max(np.abs(np.linalg.eigvals(M)))))

    def result(status, solver_name, solver_status, P=None, check=None):
        return LyapunovCertificate(
            status=status, formulation=formulation, P=P, check=check,
            solver=solver_name, solver_status=solver_status, margin=margin,
            n_vertices=V, vertex_spectral_radius=rho)

    if rho >= 1.0:
        return result("infeasible", "none",
                      f"frame product at constant parameters has spectral radius "
                      f"{rho:.6g} >= 1")
    cp = _import_cvxpy()
    solver = _check_solver(solver, cp)
    options = {} if solver_options is None else dict(solver_options)
    trans = _transitions(phases, formulation)
    tried, estimates = [], []
    res = None
    for normalisation in _NORMALISATIONS + ("feasibility",):
        if normalisation == "feasibility":
            delta0 = 0.5 * max(estimates, default=0.0)
            if not delta0 > margin:
                break
        else:
            delta0 = None
        res, retry, Pval = _solve_periodic(cp, phases, formulation, normalisation,
                                           solver, margin, options, delta0, result)
        tried.append(f"{normalisation}: {res.solver_status}")
        if not retry:
            break
        if Pval is not None:
            estimates.append(_strictness(trans, Pval))
    if len(tried) > 1:
        res = LyapunovCertificate(**{**res.__dict__, "solver_status": " | ".join(tried)})
    return res


def _strictness(trans, P):
    tr = sum(float(np.trace(v)) for v in P.values())
    if not tr > 0:
        return -math.inf
    worst = max(float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1]) for M in (
        A.T @ P[b] @ A - P[a] for A, a, b in trans))
    return -worst / tr


def _solve_periodic(cp, phases, formulation, normalisation, solver, margin,
                    options, delta0, result):
    """One SDP solve: ``(LyapunovCertificate, retry, P or None)``."""
    keys = _p_keys(phases, formulation)
    trans = _transitions(phases, formulation)
    Ps = {k: cp.Variable((n, n), symmetric=True) for k, n in keys}
    trace = sum(cp.trace(P) for P in Ps.values())
    if normalisation == "trace":
        delta, constraints, objective = 1.0, [], cp.Minimize(trace)
    elif normalisation == "strictness":
        delta = cp.Variable()
        constraints, objective = [trace == 1.0], cp.Maximize(delta)
    else:
        delta = float(delta0)
        constraints, objective = [trace == 1.0], cp.Minimize(0.0)
    for A, a, b in trans:
        M = A.T @ Ps[b] @ A - Ps[a]
        constraints.append(0.5 * (M + M.T) << -delta * np.eye(A.shape[1]))
    problem = cp.Problem(objective, constraints)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate",
                                    category=UserWarning)
            problem.solve(solver=solver, **options)
    except cp.SolverError as exc:
        return result("unverified", solver, f"SolverError: {exc}"), True, None
    status = str(problem.status)
    if status == cp.INFEASIBLE:
        return result("infeasible", solver, status), False, None
    if any(P.value is None for P in Ps.values()):
        return result("unverified", solver, status), True, None
    Pval = {k: 0.5 * (np.asarray(P.value, float) + np.asarray(P.value, float).T)
            for k, P in Ps.items()}
    check = check_periodic(phases, Pval)
    if status != cp.OPTIMAL:
        return result("unverified", solver, status, Pval, check), True, Pval
    tr = sum(float(np.trace(v)) for v in Pval.values())
    strict = (1.0 / tr if normalisation == "trace" else
              float(delta.value) if normalisation == "strictness" else delta)
    if not (tr > 0 and strict > margin):
        return result("infeasible", solver, f"{status}; strictness {strict:.3g} <= "
                      f"margin {margin:.3g}", Pval, check), False, Pval
    if not check.ok:
        return result("unverified", solver, f"{status}; numpy check failed",
                      Pval, check), False, Pval
    return result("certified", solver, status, Pval, check), False, Pval
