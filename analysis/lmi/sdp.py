"""The semidefinite programs: common and poly-quadratic Lyapunov functions.

:func:`common_lyapunov` and :func:`poly_lyapunov` solve the LMIs of
:mod:`analysis.lmi` with cvxpy (imported on first solve), trying the
normalisations in turn, and accept a point only after
:func:`~analysis.lmi.check_lyapunov`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .check import (LyapunovCertificate, _as_vertices, _check_margin, _spectral_radius,
                    _triples, check_lyapunov)

__all__ = ["FORMULATIONS", "common_lyapunov", "poly_lyapunov"]


#: Lyapunov formulations of :func:`certify_box` and :func:`certified_kd_max`.
FORMULATIONS = ("common", "poly")


def _check_solver(solver, cp):
    if not isinstance(solver, str) or solver.upper() not in \
            cp.installed_solvers():
        raise ValueError(
            f"solver={solver!r} is not an installed cvxpy solver "
            f"{tuple(cp.installed_solvers())}"
        )
    return solver.upper()


def _import_cvxpy():
    import cvxpy  # lazy: 0.7 s import, only needed to solve

    return cvxpy


def _solve_lyapunov(vertices, formulation, solver, margin, solver_options,
                    perturbation=0.0):
    A = _as_vertices(vertices)
    margin = _check_margin(margin)
    V, n, _ = A.shape
    rho = max(_spectral_radius(a) for a in A)
    if rho >= 1.0:
        return LyapunovCertificate(
            status="infeasible", formulation=formulation, P=None, check=None,
            solver="none",
            solver_status=f"vertex spectral radius {rho:.6g} >= 1",
            margin=margin, n_vertices=V, vertex_spectral_radius=rho,
        )
    eps_p = float(perturbation)
    if not (eps_p >= 0.0 and math.isfinite(eps_p)):
        raise ValueError(f"perturbation={perturbation!r} is outside [0, inf)")
    if eps_p:
        # at unit total trace ||P_j|| <= 1: strictness above this covers
        # every A_i + E, ||E|| <= eps (see check_lyapunov)
        margin = margin + 2.0 * eps_p * float(np.max(np.linalg.norm(
            A, 2, axis=(1, 2)))) + eps_p ** 2
    cp = _import_cvxpy()
    solver = _check_solver(solver, cp)
    options = {} if solver_options is None else dict(solver_options)
    tried, estimates = [], []
    for normalisation in _NORMALISATIONS:
        res, retry = _solve_once(cp, A, formulation, normalisation, solver,
                                 margin, options, rho, eps_p)
        tried.append(f"{normalisation}: {res.solver_status}")
        if not retry:
            break
        if res.P is not None:
            estimates.append(_strictness(A, res.P, formulation))
    else:
        # both inaccurate: a pure feasibility problem at half the strictness
        # their points reach usually solves to full accuracy
        delta0 = 0.5 * max(estimates, default=0.0)
        if delta0 > margin:
            res, retry = _solve_once(cp, A, formulation, "feasibility",
                                     solver, margin, options, rho, eps_p,
                                     delta0=delta0)
            tried.append(f"feasibility at {delta0:.3g}: {res.solver_status}")
    if len(tried) > 1:
        res = LyapunovCertificate(**{**res.__dict__,
                                     "solver_status": " | ".join(tried)})
    return res


#: Normalisations of the SDP, tried in this order while the solver's status
#: is inaccurate (or it raises): both have the same strict feasible set.
_NORMALISATIONS = ("trace", "strictness")


def _strictness(A, P, formulation):
    """``-max lambda(A_i' P_j A_i - P_i)`` at unit total trace of ``P``."""
    Ps = P[None] if formulation == "common" else P
    tr = float(np.trace(Ps, axis1=1, axis2=2).sum())
    if not tr > 0:
        return -math.inf
    worst = max(float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1]) for M in (
        A[i].T @ Ps[b] @ A[i] - Ps[a]
        for i, a, b in _triples(A.shape[0], formulation)))
    return -worst / tr


def _solve_once(cp, A, formulation, normalisation, solver, margin, options,
                rho, eps_p, delta0=None):
    """One SDP solve: ``(LyapunovCertificate, retry)``.

    ``retry`` is True when the solver itself failed (an error or a status
    other than optimal / infeasible), so another normalisation may help.
    """
    V, n, _ = A.shape
    identity = np.eye(n)
    n_p = 1 if formulation == "common" else V
    Ps = [cp.Variable((n, n), symmetric=True, name=f"P{k}")
          for k in range(n_p)]
    # P_i > 0 follows from the Lyapunov LMIs (module docstring) and is not
    # imposed, which saves one semidefinite cone per P_i (the cost of an
    # interior-point iteration grows with the cube of the total cone size).
    trace = sum(cp.trace(P) for P in Ps)
    if normalisation == "trace":
        delta, constraints, objective = 1.0, [], cp.Minimize(trace)
    elif normalisation == "strictness":
        delta = cp.Variable(name="delta")
        constraints, objective = [trace == 1.0], cp.Maximize(delta)
    else:  # "feasibility" at the fixed strictness delta0
        delta = float(delta0)
        constraints, objective = [trace == 1.0], cp.Minimize(0.0)
    for i, p_from, p_to in _triples(V, formulation):
        M = A[i].T @ Ps[p_to] @ A[i] - Ps[p_from]
        constraints.append(0.5 * (M + M.T) << -delta * identity)
    problem = cp.Problem(objective, constraints)

    def result(status, solver_status, P=None, check=None, retry=False):
        return LyapunovCertificate(
            status=status, formulation=formulation, P=P, check=check,
            solver=solver, solver_status=solver_status, margin=margin,
            n_vertices=V, vertex_spectral_radius=rho,
        ), retry

    try:
        with warnings.catch_warnings():
            # cvxpy warns "Solution may be inaccurate"; the status says so
            warnings.filterwarnings("ignore", message="Solution may be "
                                    "inaccurate", category=UserWarning)
            problem.solve(solver=solver, **options)
    except cp.SolverError as exc:
        return result("unverified", f"SolverError: {exc}", retry=True)
    status = str(problem.status)
    if status == cp.INFEASIBLE:
        return result("infeasible", status)
    values = [P.value for P in Ps]
    if any(v is None for v in values):
        return result("unverified", status, retry=True)
    Pval = np.asarray(values, dtype=float)
    Pval = 0.5 * (Pval + np.swapaxes(Pval, -1, -2))
    if formulation == "common":
        Pval = Pval[0]
    check = check_lyapunov(A, Pval, perturbation=eps_p)
    if status != cp.OPTIMAL:
        return result("unverified", status, Pval, check, retry=True)
    # strictness at unit total trace: delta, or 1 / trace for "trace"
    tr = float(np.trace(Pval)) if formulation == "common" else \
        float(np.trace(Pval, axis1=1, axis2=2).sum())
    strict = (1.0 / tr if normalisation == "trace" else
              float(delta.value) if normalisation == "strictness" else delta)
    if not (tr > 0 and strict > margin):
        return result("infeasible", f"{status}; strictness {strict:.3g} <= "
                      f"margin {margin:.3g}", Pval, check)
    if not check.ok:
        return result("unverified", f"{status}; numpy check failed",
                      Pval, check)
    return result("certified", status, Pval, check)


def common_lyapunov(vertices, *, solver="CLARABEL", margin=1e-7,
                    solver_options=None, perturbation=0.0):
    """Common quadratic Lyapunov function of a matrix polytope (SDP).

    Finds ``P = P'`` with ``A_i' P A_i - P <= -delta I`` for every vertex
    (discrete time; ``P > 0`` follows), ``trace(P) = 1``, with the largest
    ``delta`` (two normalisations, see the module docstring), requires
    ``delta > margin`` and checks the point with numpy
    (:func:`check_lyapunov`).

    Parameters
    ----------
    vertices : sequence of (n, n) array_like
        Vertex matrices ``A_i`` of the polytope.
    solver : str, optional
        cvxpy solver (default ``"CLARABEL"``; ``"SCS"`` works but its
        loose tolerance often fails the numpy check: ``"unverified"``).
    margin : float, optional
        Smallest accepted strictness ``delta`` at unit trace, in (0, 1);
        default 1e-7.  The numpy check itself only requires strictness
        beyond rounding.
    solver_options : dict, optional
        Extra keywords for :meth:`cvxpy.Problem.solve`.
    perturbation : float, optional
        ``eps >= 0``: certify the polytope plus every additive perturbation
        ``||E||_2 <= eps`` (the strictness must exceed
        ``margin + 2 eps max ||A_i|| + eps^2`` at unit trace, and the numpy
        check covers it; see :func:`check_lyapunov`).

    Returns
    -------
    LyapunovCertificate
        ``status`` ``"certified"`` only if the solver reported optimal and
        the numpy check passed.

    Raises
    ------
    ValueError
        For bad shapes, ``margin`` outside (0, 1) or an unknown solver.

    Examples
    --------
    >>> import numpy as np
    >>> A1 = np.array([[0.5, 0.5], [0.0, 0.5]])
    >>> cert = common_lyapunov([A1, A1.T])
    >>> cert.status, cert.check.ok, cert.contraction < 1.0
    ('certified', True, True)

    ``[[0.5, 1], [0, 0.5]]`` and its transpose have no common ``P``: their
    midpoint ``[[0.5, 0.5], [0.5, 0.5]]`` has the eigenvalue 1.

    >>> B1 = np.array([[0.5, 1.0], [0.0, 0.5]])
    >>> common_lyapunov([B1, B1.T]).status
    'infeasible'
    """
    return _solve_lyapunov(vertices, "common", solver, margin, solver_options,
                           perturbation)


def poly_lyapunov(vertices, *, solver="CLARABEL", margin=1e-7,
                  solver_options=None, common_first=True, perturbation=0.0):
    """Poly-quadratic Lyapunov function of a matrix polytope (SDP).

    Daafouz and Bernussou (2001), Theorem 2: ``P_i`` with
    ``A_i' P_j A_i - P_i <= -delta I`` for all vertex pairs ``(i, j)``
    (``i = j`` included).  ``V = x' (sum xi_i P_i) x`` is then a Lyapunov
    function of ``x[k+1] = (sum xi_i(k) A_i) x[k]`` for any time variation
    of the convex weights ``xi(k)``: the same robustness claim as
    :func:`common_lyapunov`, less conservative.

    A common ``P`` is a poly-quadratic certificate (``P_i = P``).  With
    ``common_first`` (default) the cheaper common SDP (``V`` LMIs instead of
    ``V**2``) runs first and, if it certifies, its ``P`` is returned stacked
    (``solver_status`` says so); only otherwise does the poly-quadratic SDP
    run.  This also keeps the result at least as good as the common one when
    the larger SDP runs into numerical trouble (it does on tick-level
    models whose poles sit near ``z = 1``).

    Parameters
    ----------
    vertices : sequence of (n, n) array_like
        Vertex matrices ``A_i``.
    solver, margin, solver_options, perturbation
        As for :func:`common_lyapunov`.
    common_first : bool, optional
        Try the common quadratic function first (default True).

    Returns
    -------
    LyapunovCertificate
        ``P`` has shape ``(V, n, n)``.

    Raises
    ------
    ValueError
        As for :func:`common_lyapunov`.

    Examples
    --------
    A pair with no common quadratic Lyapunov function (see the tests for
    the dual certificate) that the poly-quadratic one certifies:

    >>> import numpy as np
    >>> A1 = np.array([[0.75, 1.0], [0.0, 0.5]])
    >>> A2 = np.array([[-0.75, -0.25], [1.0, 0.0]])
    >>> common_lyapunov([A1, A2]).status, poly_lyapunov([A1, A2]).status
    ('infeasible', 'certified')
    """
    if common_first:
        A = _as_vertices(vertices)
        first = _solve_lyapunov(A, "common", solver, margin, solver_options,
                                perturbation)
        if first.certified:
            P = np.broadcast_to(first.P, A.shape).copy()
            check = check_lyapunov(A, P, perturbation=perturbation)
            if check.ok:
                return LyapunovCertificate(**{
                    **first.__dict__, "formulation": "poly", "P": P,
                    "check": check,
                    "solver_status": f"{first.solver_status} (common P)"})
        if first.solver == "none":  # a vertex is unstable: nothing to try
            return LyapunovCertificate(**{**first.__dict__,
                                          "formulation": "poly"})
    return _solve_lyapunov(vertices, "poly", solver, margin, solver_options,
                           perturbation)
