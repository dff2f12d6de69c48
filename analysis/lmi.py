r"""Robust stability certificates over parameter boxes (LMIs with cvxpy).

A user's force is never constant, nor is a human's gain.  This module
certifies that the linearised fixture loop stays asymptotically stable while
parameters (force, human gain, ``c_tau``, ...) vary *arbitrarily in time*
inside a box, with quadratic Lyapunov functions found by semidefinite
programming (cvxpy, Clarabel by default) and then checked with numpy.

Two formulations, on a list of vertex matrices ``A_1 .. A_V`` of a polytope
``conv{A_i}`` of discrete-time state matrices:

``"common"`` (:func:`common_lyapunov`)
    one ``P = P' > 0`` with ``A_i' P A_i - P < 0`` for every vertex (a common
    quadratic Lyapunov function).  Since ``A' P A - P < 0`` is convex in
    ``A`` (Schur complement), it then holds on the whole polytope:
    ``x[j+1] = A(j) x[j]`` with *any* sequence ``A(j)`` in the polytope
    converges.
``"poly"`` (:func:`poly_lyapunov`)
    the poly-quadratic (parameter-dependent) Lyapunov function of Daafouz
    and Bernussou (Syst. Control Lett. 43, 2001, Theorem 2): ``P_i > 0`` with
    ``A_i' P_j A_i - P_i < 0`` for *all pairs* ``(i, j)``.  With
    ``A(xi) = sum xi_i A_i`` and ``P(xi) = sum xi_i P_i`` (``xi`` in the unit
    simplex) the Lyapunov difference is
    ``sum_ij xi_i(k) xi_j(k+1) (A_i' P_j A_i - P_i)`` after a Schur
    complement, so ``V = x' P(xi(k)) x`` decreases for *arbitrary* time
    variation of ``xi``: the same claim as ``"common"`` (it contains it,
    ``P_i = P``), less conservative, at ``V`` matrix variables and ``V**2``
    LMIs.

Strictness and normalisation
----------------------------
The LMIs are homogeneous in ``P``; the SDP fixes the scale and measures the
strictness ``delta`` of ``A_i' P_j A_i - P_i <= -delta I`` at unit total
trace ``sum_i trace(P_i) = 1``.  Equivalent normalisations are solved in
turn, each only if the solver's status for the previous one is inaccurate
(or it raises), since Clarabel's accuracy differs between them on
ill-conditioned problems:

``"trace"``
    ``A_i' P_j A_i - P_i <= -I``, minimise ``sum_i trace(P_i)``; then
    ``delta = 1 / sum_i trace(P_i)``;
``"strictness"``
    ``sum_i trace(P_i) = 1``, ``A_i' P_j A_i - P_i <= -delta I``, maximise
    ``delta``;
``"feasibility"`` (only when both are inaccurate)
    the pure feasibility problem at half the best strictness that the two
    inaccurate points reach (measured with numpy), zero objective.  On the
    tick-level cone models, whose poles sit near ``z = 1``, Clarabel often
    cannot close the optimality gap of the first two to 1e-8 while their
    points are strictly feasible; the feasibility problem then solves to
    full accuracy.  Its point goes through the same numpy check.

A point is a candidate only if ``delta > margin`` (default ``1e-7``, 10
times Clarabel's default feasibility tolerance of 1e-8): this is the
explicit strictness margin of the LMI; a smaller optimal ``delta`` is
reported as ``"infeasible"`` (no certificate with that margin).
``P_i > 0`` needs no constraint of its own: every vertex is Schur stable
(checked first), and ``P_i - A_i' P_i A_i >= delta I`` gives
``P_i = sum_k (A_i')^k Q A_i^k > 0`` with ``Q >= delta I``; not imposing it
saves a semidefinite cone per ``P_i`` (an interior-point iteration costs
the cube of the total cone size: about 20 s for one common ``P`` of size
47 with four vertices, the human-operator models with a 0.15 s delay, on
this machine).  With ``delta > 0`` the Lyapunov function decreases by at
least the factor ``1 - delta / lambda_max(P)`` per step.

A certificate is only accepted after an independent numpy check
(:func:`check_lyapunov`): ``eigvalsh(P_i) > 0`` and ``max eigvalsh(A_i' P_j A_i - P_i) < 0`` (symmetrised), both beyond a
floating-point allowance ``64 n eps (||A_i||^2 ||P_j|| + ||P_i||)`` that
bounds the rounding of the products and of ``eigvalsh``.  The check does not
require the solver's ``margin``, only strictness; a solver that returns
points barely inside (or, to its tolerance, outside) its constraints (SCS
works to ~1e-5) fails it whenever its point is outside the strict cone, and
the result is then ``"unverified"``.

Status
------
``"certified"``
    the solver reported ``optimal`` and the numpy check passed;
``"infeasible"``
    a vertex has spectral radius >= 1 (checked with eigenvalues before any
    solve: no Lyapunov function can exist), or the solver reported the LMI
    infeasible, or its optimal strictness is at most ``margin`` (the
    solver's claim, not checked further: it means "no certificate of this
    form", never "unstable");
``"unverified"``
    anything else: a :class:`cvxpy.SolverError` (Clarabel raises it on some
    infeasible LMIs), an inaccurate status (``optimal_inaccurate``,
    ``infeasible_inaccurate``, ...), or a solution that fails the numpy
    check.  Never read as stable.

From a parameter box to a polytope of plant matrices
----------------------------------------------------
The linearised loop depends on the force ``F``, ``c_tau`` and the human
gain ``K_h`` through the fixture loop gain ``a = c (1 - c_tau) F s g``
(``g = k_d/(1 - k_d)``) and the human loop gain ``h = c c_tau K_h`` (for
the cone also through a rotation factor, below).  The tick-level matrix is
affine in ``(a, h)``, hence *multi-affine* (affine in each parameter
separately) in ``(F, c_tau, K_h)``: the images of the ``2^p``
corners of the box span a polytope that contains every matrix of the box.
This is exact in the sense that those corners are matrices of the family;
the only conservatism is the convex hull itself.  (Bounding the box's image
in the ``(a, h)`` plane by a rectangle would add points that no parameter
value realises when ``c_tau`` varies, e.g. smallest ``a`` with smallest
``h``; working in the physical parameters avoids that.)

With ``N > 1`` ticks per sensor frame the analysed matrix is the *lifted*
frame map ``A_lift = A_{N-1} ... A_0`` (the plant's exact lifting).  It is
affine in ``a`` (the held measurement enters the fixture command with the
same value at every tick of the frame, and that value is a frame-start
state), and affine in ``h`` when no human reaction can act on its own
effect within a frame, ``d + d_h + 2 > N`` (``d`` servo-delay ticks; in
particular whenever the human delay is at least a frame).  Otherwise it is
a polynomial of degree up to ``N`` in ``h`` (and in ``c_tau``, which enters
both gains), and the corner images no longer bound it.
:func:`bernstein_polytope` therefore finds the degree of the matrix in each
parameter numerically (polynomial fits that must reproduce the matrix at
test points to ``rtol``) and uses the tensor-product *Bernstein
coefficients* as vertices: the Bernstein basis polynomials are nonnegative
and sum to one on the box, so ``A(theta) = sum_alpha b_alpha(theta) C_alpha``
lies in ``conv{C_alpha}`` for every ``theta`` in the box.  For degree one the
Bernstein coefficients are the corner images themselves (exact); for higher
degree the hull is an over-bound (conservative), which the result records
(``exact`` is False).

A parameter may also enter non-polynomially: the cone's plant is
linearised about the *moving* reference, and each command applied ``A``
ticks after its sample is turned by the rotation factor
``kappa(A) = (sin((A + 1) alpha) - sin(A alpha)) / alpha``,
``alpha = c F T`` (:mod:`symbolic.derive`), smooth in ``F`` and within
~1e-4 of 1 at the paper's values.  Then the best Bernstein form up to
degree ``N + 3`` is used as an
approximation, its error ``||A(theta) - B(theta)||_2`` is measured on a
dense sample of the box, and ``10 times`` that error is carried as a
norm-bounded additive perturbation ``E`` of every vertex: the SDP must be
strict enough and the numpy check covers ``A_i + E`` for all
``||E||_2 <= eps`` (``polynomial`` is False and ``remainder`` is ``eps``).
This enclosure rests on the sampled error estimate: a numerical, not a
formal, bound.

Scaling
-------
The plant's states mix units (error, and velocity commands in the servo
delay line, whose entries grow like ``a``), so :func:`certify_box` bounds
the *balanced* family ``D^-1 A(theta) D``, ``D`` the diagonal power-of-two
scaling of :func:`scipy.linalg.matrix_balance` at the box centre.  The
similarity is exact in floating point and the Lyapunov LMIs are invariant
under it (``P = D^-1 P_b D^-1``); the SDP, the remainder and the numpy
check all run in the balanced coordinates, and
:attr:`RobustCertificate.P` maps the certificate back.  It matters for the
cone, where ``||A||`` reaches ~200 unbalanced and the remainder's margin
``2 eps ||A||`` would otherwise cost a third of the certified loop gain.

What is certified
-----------------
:func:`certify_box` and :func:`certified_kd_max` take ``time_variation``:

``"tick"`` (default)
    the parameters may change arbitrarily at *every servo tick* (the force
    is sampled every tick), and on the cone the rotation factor of every
    command is covered for *every force history* in the box (the turn from
    a sample to the application of its command depends on the forces of
    all ticks in between).  Certified on the periodic tick model of
    :mod:`analysis.tickwise` (one Lyapunov matrix per tick of the sensor
    frame).  This is what the force of a real user does.
``"frame"``
    the lifted frame model above: parameters constant within each sensor
    frame (``N`` ticks), arbitrary from frame to frame; on the cone the
    rotation factor is evaluated at the *current* force, i.e. the force is
    assumed constant from each sample to the application of its command.
    Neither assumption holds for a real user's force: the path's
    certificate then covers less than the tick-wise variation (a switching
    sequence of 1 and 4 N inside frames destabilises path/perfect from
    ``k_d = 0.1030``, below the frame-wise switching bound 0.10415), and on
    the cone with ``d = 10`` a pattern of 8 ticks at 0.5 and 17 at 2 N m
    grows 0.99042 per tick where the worst frozen vertex grows 0.98703
    (``k_d = 0.7974``).  Kept for comparison; :attr:`RobustCertificate.assumption`
    states it.

The vertex matrices are floating-point evaluations of the plant; the
certificate is exact for those matrices (and, for a non-polynomial family,
for the sampled remainder around them).  Every claim is about the
*linearised* loop.

Examples
--------
>>> import numpy as np
>>> cert = common_lyapunov([np.array([[0.5]]), np.array([[-0.9]])])
>>> cert.status, cert.contraction < 1.0
('certified', True)
>>> common_lyapunov([np.array([[1.01]])]).status
'infeasible'
"""

from __future__ import annotations

import itertools
import math
import numbers
import warnings
from dataclasses import dataclass

import numpy as np

__all__ = [
    "LyapunovCheck",
    "LyapunovCertificate",
    "check_lyapunov",
    "common_lyapunov",
    "poly_lyapunov",
    "BernsteinPolytope",
    "bernstein_polytope",
    "RobustCertificate",
    "plant_polytope",
    "certify_box",
    "CertifiedKdMax",
    "certified_kd_max",
    "BOX_PARAMETERS",
    "FORMULATIONS",
    "TIME_VARIATIONS",
]

_EPS = np.finfo(float).eps

#: Factor of the floating-point allowance of :func:`check_lyapunov`.
_FP_FACTOR = 64.0

#: Continuous plant keywords that may vary in a box.
BOX_PARAMETERS = ("force", "c_tau", "human_gain", "c", "error_scale")

#: Lyapunov formulations of :func:`certify_box` and :func:`certified_kd_max`.
FORMULATIONS = ("common", "poly")

_STATUSES = ("certified", "infeasible", "unverified")


# --------------------------------------------------------------------------
# result objects
# --------------------------------------------------------------------------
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


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------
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


def _spectral_radius(A):
    return float(np.max(np.abs(np.linalg.eigvals(A))))


# --------------------------------------------------------------------------
# numpy verification
# --------------------------------------------------------------------------
def _triples(n_vertices, formulation):
    """(vertex i, P index from, P index to) for each Lyapunov difference."""
    if formulation == "common":
        return [(i, 0, 0) for i in range(n_vertices)]
    return [(i, i, j) for i in range(n_vertices) for j in range(n_vertices)]


def check_lyapunov(vertices, P, *, perturbation=0.0):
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
        ok = ok and lam < -slack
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
    )


# --------------------------------------------------------------------------
# the SDPs
# --------------------------------------------------------------------------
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


# --------------------------------------------------------------------------
# polytopic bound of a polynomial matrix family (Bernstein coefficients)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class BernsteinPolytope:
    """Vertices of a polytope containing ``A(theta)`` for theta in a box.

    Attributes
    ----------
    vertices : numpy.ndarray
        ``(V, n, n)`` Bernstein coefficients (control points); every
        ``A(theta)`` of the box is a convex combination of them, up to
        :attr:`remainder`.
    names : tuple of str
        Parameter names (box axes).
    lower, upper : tuple of float
        Box bounds.
    degrees : tuple of int
        Degree of the Bernstein form in each parameter, found numerically
        (0: ``A`` does not depend on it).
    polynomial : bool
        True when the Bernstein form reproduces ``A`` to rounding level
        (sampled spectral-norm error <= 1e-12 of the largest norm): ``A`` is
        a polynomial of these degrees.  False: the form is an approximation
        (some parameter enters otherwise).
    exact : bool
        True when ``A`` is multi-affine (polynomial, every degree <= 1): the
        vertices are the images of the box corners, members of the family.
    fit_error : float
        Largest spectral-norm error ``||A(theta) - B(theta)||_2`` of the
        Bernstein form ``B`` found on a dense sample of the box.
    remainder : float
        Bound used for ``||A(theta) - B(theta)||_2`` over the box: 0 for a
        polynomial family (the form is exact up to rounding), else
        ``10 * fit_error`` (an estimate from the sample, not a proof).
    scaling : numpy.ndarray or None
        When set (:func:`plant_polytope` with ``balance=True``), the family
        is ``D^-1 A(theta) D`` with ``D = diag(scaling)``, powers of two.
    """

    vertices: np.ndarray
    names: tuple
    lower: tuple
    upper: tuple
    degrees: tuple
    polynomial: bool
    exact: bool
    fit_error: float
    remainder: float
    scaling: np.ndarray | None = None


#: Safety factor on the sampled approximation error of a non-polynomial
#: family (the remainder bound of :class:`BernsteinPolytope`).
_REMAINDER_FACTOR = 10.0

#: Relative (to the largest spectral norm) fit error up to which the
#: Bernstein form counts as exact (rounding of the plant evaluation and of
#: the Bernstein interpolation, degree <= ~13).
_ROUNDING_RTOL = 1e-12


def _lobatto(d):
    """Chebyshev-Lobatto nodes on [0, 1] (d + 1 points; midpoint for d=0)."""
    if d == 0:
        return np.array([0.5])
    t = 0.5 * (1.0 - np.cos(np.pi * np.arange(d + 1) / d))
    t[0], t[-1] = 0.0, 1.0
    return t


def _bernstein_basis(t, d):
    """Matrix ``B[k, i] = C(d, i) t_k^i (1 - t_k)^(d - i)``."""
    t = np.asarray(t, dtype=float)[:, None]
    i = np.arange(d + 1)
    binom = np.array([math.comb(d, k) for k in i], dtype=float)
    return binom * t ** i * (1.0 - t) ** (d - i)


def _apply_along(tensor, matrix, axis):
    """Multiply ``tensor`` by ``matrix`` along ``axis``."""
    moved = np.moveaxis(tensor, axis, 0)
    out = np.tensordot(matrix, moved, axes=(1, 0))
    return np.moveaxis(out, 0, axis)


def _bernstein_eval(coef, degrees, t):
    """Tensor Bernstein form at points ``t`` (M, p) in [0, 1]^p: (M, n, n)."""
    p = len(degrees)
    out = []
    for m in range(t.shape[0]):
        w = coef
        for j in range(p):  # contract the leading parameter axis each time
            w = np.tensordot(_bernstein_basis(t[m, j:j + 1], degrees[j])[0],
                             w, axes=(0, 0))
        out.append(w)
    return np.asarray(out)


def bernstein_polytope(fun, names, lower, upper, *, max_degree=2,
                       rtol=1e-8, approx_rtol=1e-4, n_sample=256, seed=0):
    """Polytope containing a matrix family over a box (Bernstein form).

    Parameters
    ----------
    fun : callable
        ``fun(theta)`` with ``theta`` of shape ``(M, p)`` (parameter values,
        one row per point) returns the matrices ``(M, n, n)``.
    names : sequence of str
        The ``p`` parameter names.
    lower, upper : sequence of float
        Box bounds, ``lower <= upper`` (equal bounds: a fixed parameter).
    max_degree : int, optional
        Largest degree tried in each parameter.
    rtol : float, optional
        Relative tolerance (to the largest entry) under which a fit of
        degree ``d`` counts as exact: the family is polynomial.
    approx_rtol : float, optional
        Largest relative fit error accepted for a non-polynomial parameter
        (then the best degree up to ``max_degree`` is used and the family
        gets a :attr:`~BernsteinPolytope.remainder`).
    n_sample : int, optional
        Random points (plus the box corners) on which the final form is
        compared with ``fun``.
    seed : int, optional
        Seed of the test points (``numpy.random.default_rng``).

    Returns
    -------
    BernsteinPolytope
        Vertices, degrees, the measured fit error and the remainder bound.

    Raises
    ------
    ValueError
        For inconsistent bounds.
    RuntimeError
        If no degree up to ``max_degree`` fits a parameter to
        ``approx_rtol``.

    Examples
    --------
    ``A = [[theta^2]]`` on ``[0, 1]``: Bernstein coefficients 0, 0, 1.

    >>> import numpy as np
    >>> poly = bernstein_polytope(lambda th: th[:, :1, None] ** 2, ["x"],
    ...                           [0.0], [1.0])
    >>> poly.degrees, poly.exact, poly.vertices.ravel().round(12).tolist()
    ((2,), False, [0.0, 0.0, 1.0])
    """
    names = tuple(names)
    lo = np.asarray(lower, dtype=float).ravel()
    hi = np.asarray(upper, dtype=float).ravel()
    p = len(names)
    if lo.shape != (p,) or hi.shape != (p,):
        raise ValueError(
            f"lower and upper must have {p} entries (one per name); got "
            f"{lo.shape} and {hi.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("box bounds must be finite")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"{names[k]} range ({lo[k]:g}, {hi[k]:g}) has lower > upper"
        )
    width = hi - lo

    def evaluate(t):  # t (M, p) in [0, 1]^p
        return np.asarray(fun(lo + t * width), dtype=float)

    rng = np.random.default_rng(seed)
    degrees, polynomial = [], True
    for j in range(p):
        if width[j] == 0.0:
            degrees.append(0)
            continue
        others = [k for k in range(p) if k != j]
        base = [np.full(p, 0.5)]
        for corner in itertools.product((0.0, 1.0), repeat=len(others)):
            b = np.full(p, 0.5)
            b[others] = corner
            base.append(b)
        base = np.asarray(base)
        errors = []
        for d in range(0, max_degree + 1):
            nodes = _lobatto(d)
            tests = rng.uniform(0.02, 0.98, size=3)
            ts = np.concatenate([nodes, tests])
            pts = np.repeat(base, ts.size, axis=0)
            pts[:, j] = np.tile(ts, base.shape[0])
            vals = evaluate(pts).reshape(base.shape[0], ts.size, -1)
            scale = max(float(np.max(np.abs(vals))), np.finfo(float).tiny)
            coef = np.linalg.solve(_bernstein_basis(nodes, d),
                                   np.moveaxis(vals[:, : d + 1], 1, 0)
                                   .reshape(d + 1, -1))
            pred = (_bernstein_basis(tests, d) @ coef).reshape(
                tests.size, base.shape[0], -1)
            err = np.max(np.abs(pred - np.moveaxis(vals[:, d + 1:], 1, 0)))
            errors.append(err / scale)
            if errors[-1] <= rtol:
                break
        if errors[-1] <= rtol:
            degrees.append(len(errors) - 1)
            continue
        best = int(np.argmin(errors))
        if errors[best] > approx_rtol:
            raise RuntimeError(
                f"the matrix is not approximated by a polynomial of degree "
                f"<= {max_degree} in {names[j]} over [{lo[j]:g}, {hi[j]:g}] "
                f"(best relative error {errors[best]:.3g} > {approx_rtol:g})"
            )
        degrees.append(best)
        polynomial = False
    grids = [_lobatto(d) if width[j] > 0 else np.array([0.0])
             for j, d in enumerate(degrees)]
    mesh = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1)
    values = evaluate(mesh.reshape(-1, p))
    n = values.shape[-1]
    coef = values.reshape(*[g.size for g in grids], n, n)
    for j, d in enumerate(degrees):
        if d >= 2:  # d = 0, 1: Lobatto nodes give an identity basis matrix
            coef = _apply_along(coef, np.linalg.inv(_bernstein_basis(
                grids[j], d)), j)
    vertices = coef.reshape(-1, n, n)
    # compare the tensor Bernstein form with fun on a sample of the box
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=p)))
    tests = np.concatenate([corners.reshape(-1, p),
                            rng.uniform(0.0, 1.0, size=(n_sample, p))])
    truth = evaluate(tests)
    diff = _bernstein_eval(coef, degrees, tests) - truth
    fit = float(np.max(np.linalg.norm(diff, 2, axis=(1, 2)))) if p else 0.0
    scale = max(float(np.max(np.linalg.norm(truth, 2, axis=(1, 2)))),
                np.finfo(float).tiny)
    if polynomial and fit > 10 * rtol * scale:
        raise RuntimeError(
            f"Bernstein form of degrees {tuple(degrees)} misses the matrix "
            f"by {fit / scale:.3g} (relative) at a test point"
        )
    # above the rounding level the form is treated as an approximation
    # (whatever the degree search concluded) and its error is carried
    polynomial = polynomial and fit <= _ROUNDING_RTOL * scale
    return BernsteinPolytope(
        vertices=vertices, names=names, lower=tuple(map(float, lo)),
        upper=tuple(map(float, hi)), degrees=tuple(degrees),
        polynomial=polynomial,
        exact=polynomial and all(d <= 1 for d in degrees), fit_error=fit,
        remainder=0.0 if polynomial else _REMAINDER_FACTOR * fit,
    )


# --------------------------------------------------------------------------
# the fixture plant over a parameter box
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustCertificate:
    """Robust stability certificate of the fixture loop over a box.

    Attributes
    ----------
    status : {"certified", "infeasible", "unverified"}
        Status of :attr:`certificate` (only ``"certified"`` means stable).
    task, user : str
        The model.
    k_d : float
        Closed-loop gain of eq. (11).
    certificate : LyapunovCertificate
        The SDP result on the polytope's vertices, in the balanced
        coordinates of :attr:`polytope` (``x_b = D^-1 x``); :attr:`P` is the
        certificate in the plant's own coordinates.
    polytope : BernsteinPolytope or analysis.tickwise.TickFamily
        Vertices of the balanced family (lifted, or per tick phase), box,
        scaling.
    time_variation : {"tick-wise", "frame-wise"}
        ``"tick-wise"``: the parameters may change at every servo tick;
        ``"frame-wise"`` (lifted model, ``N > 1``): constant within a sensor
        frame, arbitrary from frame to frame.
    dt : float
        Sampling time of the certified model (s).
    assumption : str
        What the claim assumes beyond the box and the linearisation
        (``"none"`` when nothing): the frame-wise constancy, and on the cone
        how the force's history enters the rotation factor.
    """

    status: str
    task: str
    user: str
    k_d: float
    certificate: LyapunovCertificate
    polytope: object
    time_variation: str
    dt: float
    assumption: str = "none"

    @property
    def certified(self):
        """True only for a verified certificate."""
        return self.status == "certified"

    @property
    def P(self):
        """Lyapunov matrix (or matrices) in the plant's coordinates.

        ``P = D^-1 Pb D^-1`` from the balanced certificate ``Pb``; None
        without a point.  For a tick-wise certificate a dict: phase (or
        ``(phase, vertex)``) to the matrix of that phase's state.
        """
        Pb = self.certificate.P
        if Pb is None:
            return None
        if isinstance(Pb, dict):
            scs = getattr(self.polytope, "scalings", ())
            out = {}
            for key, M in Pb.items():
                i = key if isinstance(key, (int, np.integer)) else key[0]
                sc = scs[i] if scs else np.ones(M.shape[0])
                out[key] = M / (sc[:, None] * sc[None, :])
            return out
        sc = self.polytope.scaling
        if sc is None:
            return Pb
        return Pb / (sc[:, None] * sc[None, :])

    @property
    def claim(self):
        """One sentence stating what was (or would be) certified."""
        box = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in zip(
            self.polytope.names, self.polytope.lower, self.polytope.upper))
        when = ("changing arbitrarily every servo tick"
                if self.time_variation == "tick-wise" else
                "constant within each sensor frame and changing arbitrarily "
                "from frame to frame")
        hull = "" if self.polytope.exact else (
            " (over-bounded: conservative)"
            if self.polytope.polynomial else
            f" (Bernstein approximation plus a sampled remainder bound "
            f"{self.polytope.remainder:.2g}: numerical enclosure)")
        history = getattr(self.polytope, "history", "")
        extra = f"; {history}" if history else ""
        assume = "" if self.assumption == "none" else \
            f"; ASSUMES {self.assumption}"
        return (f"linearised {self.task}/{self.user} loop with k_d = "
                f"{self.k_d:g} asymptotically stable for "
                f"{box or 'fixed parameters'} "
                f"{when}{hull}{extra}{assume}")


def _design_keywords(task, user, params):
    """The canonical keywords: ``paper_design`` defaults updated by params."""
    from models.params import paper_design

    if "k_d" in params:
        raise TypeError("k_d is not a keyword here (it is an argument or "
                        "the bisected variable)")
    if "kind" in params:
        raise TypeError("kind is not a keyword here (the closed loop is used)")
    from models.params import CONTROLLER_KEYWORDS

    kw = paper_design(task, user)
    del kw["k_d"]
    unknown = sorted(set(params) - set(kw) - {"sensor_period"}
                     - set(CONTROLLER_KEYWORDS))
    if unknown:
        raise TypeError(
            f"unexpected keyword argument(s) {unknown}; allowed: "
            f"{sorted(kw) + list(CONTROLLER_KEYWORDS)}"
        )
    kw.update(params)
    return kw


def _require_box(box):
    """A ValueError for an empty box (nothing varies: nothing to certify)."""
    if not box:
        raise ValueError(
            f"box={{}} is empty: give at least one parameter range, name -> "
            f"(lo, hi), name one of {BOX_PARAMETERS} (for a fixed plant use "
            f"common_lyapunov on its matrix, or analysis.stable_kd_intervals)"
        )


def _check_box(box, params):
    """Validated box: dict name -> (lo, hi) of floats (may be empty: the
    public entry points call :func:`_require_box`)."""
    from models._checks import check_range

    if not isinstance(box, dict):
        raise ValueError(f"box={box!r} must be a dict name -> (lo, hi)")
    out = {}
    for name, rng in box.items():
        if name not in BOX_PARAMETERS:
            raise ValueError(
                f"box parameter {name!r} is not one of {BOX_PARAMETERS}"
            )
        if name in params:
            raise TypeError(
                f"{name} is given both as a keyword and in box; give one"
            )
        bad_pair = ValueError(f"box[{name!r}]={rng!r} must be a pair (lo, hi) of reals")
        if isinstance(rng, (str, bytes)) or not hasattr(rng, "__len__") or len(rng) != 2:
            raise bad_pair
        try:
            lo, hi = (float(check_range(v, f"box[{name!r}]", None, None, lo_open=True,
                                        hi_open=True)) for v in rng)
        except ValueError as exc:
            raise bad_pair from exc
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise ValueError(
                f"box[{name!r}]=({lo:g}, {hi:g}) must be finite with lo <= hi"
            )
        out[name] = (lo, hi)
    return out


def plant_polytope(task, user, *, k_d, box, rtol=1e-8, balance=False,
                   **params):
    """Vertices of a polytope containing the plant over a parameter box.

    The closed-loop state matrix of :func:`symbolic.plant_arrays` is
    evaluated over the box and bounded by :func:`bernstein_polytope`; its
    degree in each box parameter is found numerically (at most ``N + 3``
    tried, ``N`` the ticks per sensor frame; a polynomial plant has degree
    at most ``N``).

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    k_d : float
        Closed-loop gain of eq. (11), in [0, 1).
    box : dict
        ``name -> (lo, hi)`` for names in :data:`BOX_PARAMETERS` (SI units
        of the plant keywords: ``force`` N or N m, ``human_gain`` N/m or
        N m/rad, ``c_tau`` in [0, 1], ...).
    rtol : float, optional
        Relative tolerance of the polynomial fits.
    balance : bool, optional
        Bound the balanced family ``D^-1 A D`` instead, ``D`` the diagonal
        power-of-two scaling of :func:`scipy.linalg.matrix_balance` of
        ``|A|`` at the box centre (an exact similarity in floating point;
        the Lyapunov LMIs are invariant under it, ``P = D^-1 Pb D^-1``, and
        it shrinks ``||A||``, which the remainder's margin scales with).
    **params
        Other keywords of :func:`symbolic.plant_arrays` (without ``k_d``);
        unspecified ones default to :func:`models.params.paper_design`.

    Returns
    -------
    BernsteinPolytope

    Raises
    ------
    ValueError
        For a bad box or plant keyword value.
    TypeError
        For unknown keywords, or a parameter given both ways.

    Examples
    --------
    The force enters the path's loop gain linearly (lifted model, three
    states): two vertices, exact.

    >>> poly = plant_polytope("path", "perfect", k_d=0.05,
    ...                       box={"force": (1.0, 4.0)})
    >>> poly.degrees, poly.exact, poly.vertices.shape
    ((1,), True, (2, 3, 3))
    """
    box = _check_box(box, params)
    kw = _design_keywords(task, user, params)
    _require_box(box)
    for name in box:
        kw.pop(name, None)
    from symbolic import plant_arrays

    names = tuple(box)
    base = plant_arrays(task, user, kind="closed", k_d=k_d, **kw,
                        **{n: 0.5 * (box[n][0] + box[n][1]) for n in names})
    n_ticks = base.structure["sensor_ticks"]
    sc = None
    if balance:
        from scipy.linalg import matrix_balance

        _, (sc, _) = matrix_balance(np.abs(base.A), permute=False,
                                    separate=True)
        sc = np.clip(np.asarray(sc, dtype=float), 2.0 ** -30, 2.0 ** 30)

    def fun(theta):
        theta = np.asarray(theta, dtype=float)
        A = plant_arrays(task, user, kind="closed", k_d=k_d, **kw,
                         **{n: theta[:, j] for j, n in enumerate(names)}).A
        A = np.broadcast_to(A, (theta.shape[0],) + A.shape[-2:])
        return A if sc is None else A * sc[None, None, :] / sc[None, :, None]

    poly = bernstein_polytope(
        fun, names, [box[n][0] for n in names], [box[n][1] for n in names],
        max_degree=n_ticks + 3, rtol=rtol,
    )
    return poly if sc is None else BernsteinPolytope(
        **{**poly.__dict__, "scaling": sc})


#: ``time_variation`` values of :func:`certify_box` and :func:`certified_kd_max`.
TIME_VARIATIONS = ("tick", "frame")


def _check_time_variation(time_variation):
    if time_variation not in TIME_VARIATIONS:
        raise ValueError(f"time_variation={time_variation!r} is not one of "
                         f"{TIME_VARIATIONS}")
    return time_variation


def _frame_assumption(task, user, kw):
    """The assumptions of the lifted (frame-wise) model, as one phrase."""
    from symbolic.plants import _moving_frame

    variation, dt = _time_variation_dt(task, user, kw)
    parts = []
    if variation == "frame-wise":
        parts.append("the parameters constant within each sensor frame (the "
                     "force is sampled every servo tick: tick-wise variation "
                     "is not covered)")
    if _moving_frame(task, user):
        parts.append("the force constant from each sample to the application "
                     "of its command (the rotation factor uses the current "
                     "force; a varying force's history is not covered)")
    return " and ".join(parts) if parts else "none"


def _time_variation_dt(task, user, kw):
    from symbolic import structure_of

    st = structure_of(servo_period=kw["servo_period"],
                      servo_delay=kw.get("servo_delay", 0.0),
                      sensor_period=kw.get("sensor_period"),
                      sensor_latency=kw.get("sensor_latency", 0.0),
                      human_delay=kw.get("human_delay", 0.0))
    if st.sensor_ticks == 1:
        return "tick-wise", float(kw["servo_period"])
    return "frame-wise", float(kw["sensor_period"])


def _solver_for(formulation):
    if formulation not in FORMULATIONS:
        raise ValueError(
            f"formulation={formulation!r} is not one of {FORMULATIONS}"
        )
    return common_lyapunov if formulation == "common" else poly_lyapunov


def certify_box(task, user, *, k_d, box, formulation="common",
                solver="CLARABEL", margin=1e-7, time_variation="tick", **params):
    """Certify the fixture loop over a box of time-varying parameters.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    k_d : float
        Closed-loop gain of eq. (11), in [0, 1).
    box : dict
        ``name -> (lo, hi)``, see :func:`plant_polytope`.
    formulation : {"common", "poly"}, optional
        Common quadratic (:func:`common_lyapunov`) or poly-quadratic
        (:func:`poly_lyapunov`) Lyapunov function (periodic ones for
        ``time_variation="tick"``, :func:`analysis.tickwise.periodic_lyapunov`).
    solver, margin
        As for :func:`common_lyapunov`.
    time_variation : {"tick", "frame"}, optional
        ``"tick"`` (default): the parameters may change at every servo tick,
        the cone's rotation factor over every force history
        (:mod:`analysis.tickwise`; ``N`` times the SDP variables of the
        lifted model, see its "Cost" section: too slow for the 47-state
        operator delay line).  ``"frame"``: the lifted model, which
        assumes them constant within each sensor frame and (cone) the force
        constant from sample to application; the result's ``assumption``
        and ``claim`` say so.
    **params
        Other plant keywords (default :func:`models.params.paper_design`).

    Returns
    -------
    RobustCertificate
        ``.claim`` states what a ``"certified"`` status means,
        ``.assumption`` what it assumes.

    Raises
    ------
    ValueError, TypeError
        As for :func:`plant_polytope`; ValueError for an unknown
        formulation or time variation.

    Examples
    --------
    >>> r = certify_box("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)})
    >>> r.status, r.time_variation, r.assumption
    ('certified', 'tick-wise', 'none')
    >>> f = certify_box("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)},
    ...                 time_variation="frame")
    >>> f.time_variation, f.assumption.startswith("the parameters constant")
    ('frame-wise', True)
    """
    solve = _solver_for(formulation)
    _check_time_variation(time_variation)
    kw = _design_keywords(task, user, params)
    _check_box(box, params)
    _require_box(box)
    if time_variation == "tick":
        from .tickwise import periodic_lyapunov, tick_family

        fam = tick_family(task, user, k_d=k_d, box=box, **params)
        cert = periodic_lyapunov(fam.phases, formulation=formulation,
                                 solver=solver, margin=margin)
        return RobustCertificate(
            status=cert.status, task=task, user=user, k_d=float(k_d),
            certificate=cert, polytope=fam, time_variation="tick-wise",
            dt=fam.dt, assumption="none")
    poly = plant_polytope(task, user, k_d=k_d, box=box, balance=True,
                          **params)
    cert = solve(poly.vertices, solver=solver, margin=margin,
                 perturbation=poly.remainder)
    for name in box:
        kw.pop(name, None)
    variation, dt = _time_variation_dt(task, user, kw)
    return RobustCertificate(
        status=cert.status, task=task, user=user, k_d=float(k_d),
        certificate=cert, polytope=poly, time_variation=variation, dt=dt,
        assumption=_frame_assumption(task, user, kw),
    )


# --------------------------------------------------------------------------
# bisection on k_d
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class CertifiedKdMax:
    """Largest certified ``k_d`` over a box (:func:`certified_kd_max`).

    Attributes
    ----------
    k_d_max : float or None
        Largest ``k_d`` found certified (re-verified with numpy at the end);
        None if no scanned value was certified.
    k_d_upper : float
        Smallest scanned value above ``k_d_max`` that was not certified
        (``k_d_upper - k_d_max <= k_d_tol`` after the bisection).
    k_d_tol : float
        Bisection tolerance on ``k_d``.
    frozen_bound : tuple of float
        ``(lo, hi)``: the intersection over the box corners of the lowest
        exactly stable ``k_d`` piece (:func:`analysis.stable_kd_intervals`);
        every certified ``k_d`` lies in it.
    formulation : str
        ``"common"`` or ``"poly"``.
    steps : tuple of (float, str)
        Every ``(k_d, status)`` evaluated, in order.
    certificate : RobustCertificate or None
        The certificate at ``k_d_max`` (its ``claim`` and ``assumption``
        say what is proved).
    time_variation : {"tick-wise", "frame-wise"}
        Of the certified model (see :func:`certify_box`).
    variation_assumption : str
        What the certificates assume about the time variation (``"none"``
        for ``time_variation="tick"``).
    assumption : str
        The monotonicity assumption of the search.
    """

    task: str
    user: str
    k_d_max: float | None
    k_d_upper: float
    k_d_tol: float
    frozen_bound: tuple
    formulation: str
    steps: tuple
    certificate: RobustCertificate | None
    time_variation: str = "tick-wise"
    variation_assumption: str = "none"
    assumption: str = (
        "the certified set of k_d is an interval starting at the frozen "
        "lower bound; if not, k_d_max is still certified but may not be the "
        "largest certified value"
    )


def _bisect_certified(certify, lo, hi, *, tol, n_scan):
    """Largest certified value in (lo, hi) by scan and bisection.

    ``certify(x)`` returns an object with ``.certified``.  Scans
    ``lo + (hi - lo) f`` for ``f = (n-1)/n, ..., 1/n, 1/(2n), ..., 1/(64n)``
    from the top until a value is certified, then bisects between it and
    the value above (``hi`` itself is never evaluated: it is assumed
    uncertifiable, e.g. a frozen stability boundary).
    Returns ``(best, upper, best_result, steps)``.
    """
    fractions = [j / n_scan for j in range(n_scan - 1, 0, -1)]
    fractions += [1.0 / (n_scan * 2 ** j) for j in range(1, 7)]
    steps = []
    upper, best, best_result = hi, None, None
    for f in fractions:
        x = lo + (hi - lo) * f
        res = certify(x)
        steps.append((x, res.status))
        if res.certified:
            best, best_result = x, res
            break
        upper = x
    if best is None:
        return None, upper, None, steps
    while upper - best > tol:
        x = 0.5 * (best + upper)
        res = certify(x)
        steps.append((x, res.status))
        if res.certified:
            best, best_result = x, res
        else:
            upper = x
    return best, upper, best_result, steps


def _frozen_bound(task, user, box, kw):
    """Intersection over the box corners of the lowest stable k_d piece."""
    from analysis.stability import stable_kd_intervals

    names = tuple(box)
    lo, hi = 0.0, 1.0
    for corner in itertools.product(*(box[n] for n in names)):
        res = stable_kd_intervals(task, user, **kw,
                                  **dict(zip(names, corner)))
        if not res.intervals:
            return (0.0, 0.0)
        plo, phi = res.intervals[0]
        lo, hi = max(lo, float(plo)), min(hi, float(phi))
    return (lo, hi) if lo < hi else (lo, lo)


def certified_kd_max(task, user, *, box, k_d_tol=1e-3, formulation="common",
                     solver="CLARABEL", margin=1e-7, k_d_range=None,
                     n_scan=8, time_variation="tick", **params):
    """Largest ``k_d`` certified stable over a box of time-varying parameters.

    Scan and bisection on ``k_d`` with :func:`certify_box` at each step.
    The search interval is the frozen-parameter bound: the lowest exactly
    stable piece of ``k_d`` (:func:`analysis.stable_kd_intervals`) at every
    corner of the box, intersected (a certified ``k_d`` must be stable at
    every corner, so the certified bound never exceeds it).

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    box : dict
        ``name -> (lo, hi)``, see :func:`plant_polytope`.
    k_d_tol : float, optional
        Bisection tolerance on ``k_d`` (> 0).
    formulation : {"common", "poly"}, optional
        Lyapunov formulation.
    solver, margin
        As for :func:`common_lyapunov`.
    k_d_range : (float, float), optional
        Search interval ``(lo, hi)`` instead of the frozen bound (``hi`` is
        assumed not certifiable and never evaluated).
    n_scan : int, optional
        Number of scan intervals (>= 2) before the bisection.
    time_variation : {"tick", "frame"}, optional
        As for :func:`certify_box` (default ``"tick"``: every servo tick,
        every force history).
    **params
        Other plant keywords (default :func:`models.params.paper_design`).

    Returns
    -------
    CertifiedKdMax
        ``k_d_max`` is certified (its certificate is re-checked with numpy
        on freshly evaluated vertices); ``k_d_upper`` is not.

    Raises
    ------
    ValueError, TypeError
        For bad arguments (named in the message).

    Notes
    -----
    Assumption (monotone search): the certified ``k_d`` form an interval
    starting at the lower end of the search interval.  The search is safe
    without it: ``k_d_max`` is always a value that was certified, only its
    optimality rests on the assumption.

    Examples
    --------
    Perfect user without delays, ``N = 1``: ``e[k+1] = (1 - T a) e[k]`` is
    scalar, so a common ``P`` is exact and the bound is the frozen one at the
    largest force, ``k_d* = G / (1 + G)``, ``G = 2 / (T c (1 - c_tau) F s)``
    (the path with its error sampled every tick):

    >>> T = 1 / 300
    >>> r = certified_kd_max("path", "perfect", box={"force": (1.0, 4.0)},
    ...                      servo_delay=0.0, sensor_period=T,
    ...                      sensor_latency=0.0)
    >>> G = 2 / (T * 0.004 * 0.7 * 4.0 * 22360.679774997898)
    >>> round(r.frozen_bound[1], 9) == round(G / (1 + G), 9)
    True
    >>> r.k_d_max <= G / (1 + G) <= r.k_d_upper
    True
    >>> r.k_d_upper - r.k_d_max <= 1e-3
    True
    """
    if isinstance(k_d_tol, bool) or not isinstance(k_d_tol, numbers.Real) \
            or not (0.0 < float(k_d_tol) < 1.0):
        raise ValueError(f"k_d_tol={k_d_tol!r} is outside (0, 1)")
    if isinstance(n_scan, bool) or not isinstance(n_scan, numbers.Integral) \
            or n_scan < 2:
        raise ValueError(f"n_scan={n_scan!r} must be an integer >= 2")
    _solver_for(formulation)
    _check_time_variation(time_variation)
    box = _check_box(box, params)
    kw = _design_keywords(task, user, params)
    for name in box:
        kw.pop(name, None)
    if k_d_range is None:
        _require_box(box)
        bound = _frozen_bound(task, user, box, kw)
    else:
        try:
            bound = tuple(float(v) for v in k_d_range)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"k_d_range={k_d_range!r} must be a pair (lo, hi)") from exc
        if len(bound) != 2 or not (0.0 <= bound[0] < bound[1] <= 1.0):
            raise ValueError(
                f"k_d_range={k_d_range!r} must satisfy 0 <= lo < hi <= 1")
    _require_box(box)
    lo, hi = bound

    def certify(k_d):
        return certify_box(task, user, k_d=k_d, box=box,
                           formulation=formulation, solver=solver,
                           margin=margin, time_variation=time_variation, **kw)

    if time_variation == "tick":
        variation, assumed = "tick-wise", "none"
    else:
        variation = _time_variation_dt(task, user, kw)[0]
        assumed = _frame_assumption(task, user, kw)
    if hi <= lo:
        return CertifiedKdMax(task, user, None, hi, float(k_d_tol), bound,
                              formulation, (), None, variation, assumed)
    best, upper, best_res, steps = _bisect_certified(
        certify, lo, hi, tol=float(k_d_tol), n_scan=int(n_scan))
    if best is not None:
        # re-verify the final certificate on freshly evaluated vertices
        if time_variation == "tick":
            from .tickwise import check_periodic, tick_family

            fam = tick_family(task, user, k_d=best, box=box, **kw)
            ok = check_periodic(fam.phases, best_res.certificate.P).ok
        else:
            poly = plant_polytope(task, user, k_d=best, box=box, balance=True,
                                  **kw)
            ok = check_lyapunov(poly.vertices, best_res.certificate.P,
                                perturbation=poly.remainder).ok
        if not ok:
            raise RuntimeError(  # pragma: no cover - would be a bug
                f"the certificate at k_d={best:g} fails its re-check")
    return CertifiedKdMax(
        task=task, user=user, k_d_max=best, k_d_upper=upper,
        k_d_tol=float(k_d_tol), frozen_bound=bound, formulation=formulation,
        steps=tuple(steps), certificate=best_res, time_variation=variation,
        variation_assumption=assumed,
    )
