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
floating-point allowance ``64 n eps (||A_i||^2 ||P_j|| + ||P_i||)`` (an
estimate), and a proof: ``P_i - A'^T P_j A'`` and ``P_i`` positive definite
for every ``A'`` within ``1e-11`` of ``A_i`` entrywise (the vertices' own
construction allowance, :data:`analysis.matrix_verdict.MATRIX_ETA`), by
Higham's rounding bound of the products and Rump's shifted Cholesky test
(:mod:`analysis.matrix_verdict`).  The check does not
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
certificate is proved for those matrices and every matrix within ``1e-11``
of them entrywise (and, for a non-polynomial family, for the sampled
remainder around them: :attr:`RobustCertificate.proof` is then
``"numerical enclosure"``).  Every claim is about the *linearised* loop.

Modules
-------
``check``
    :func:`check_lyapunov`, the numpy check every certificate passes;
    :class:`LyapunovCheck`, :class:`LyapunovCertificate`.
``sdp``
    :func:`common_lyapunov`, :func:`poly_lyapunov`: the SDPs (cvxpy, lazy).
``bernstein``
    :func:`bernstein_polytope`: a polytope containing a matrix family over
    a box.
``box``
    :func:`plant_polytope`, :func:`certify_box`: the fixture's plant over a
    parameter box.
``kdmax``
    :func:`certified_kd_max`: bisection on ``k_d``.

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

# the private names are imported from here by analysis.tickwise and the tests
from .bernstein import BernsteinPolytope, bernstein_polytope
from .box import (BOX_PARAMETERS, TIME_VARIATIONS, RobustCertificate, _check_box,  # noqa: F401
                  _design_keywords, certify_box, plant_polytope)
from .check import (_STATUSES, LyapunovCertificate, LyapunovCheck, _check_margin,  # noqa: F401
                    check_lyapunov)
from .kdmax import CertifiedKdMax, certified_kd_max
from .sdp import (_NORMALISATIONS, FORMULATIONS, _check_solver, _import_cvxpy,  # noqa: F401
                  common_lyapunov, poly_lyapunov)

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
