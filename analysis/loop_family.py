r"""Stable gain sets and certificates of a family of loops.

:func:`family_gain_intervals` and :func:`certify_family`, described in
:mod:`analysis.loops`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from ._common import _spectral_radius
from .loop_sets import (_NOTE, _TOL, _assemble_proved, _check_bounds, _resolution_note,
                        _unproved_note, _unresolved)
from .stability import Crossing, StableSet


#: Largest order of :func:`family_gain_intervals` (its quadratic eigenvalue
#: problem has size ``2 n^2``: order 24 is a 1152-dimensional QZ, ~10 s).
_MAX_FAMILY_ORDER = 24


def _family_matrices(family, dt):
    """``(A0, A1, dt)`` of ``A(k) = A0 + k A1``, checked at extra gains.

    python-control is looked up after each call, not imported (a system of
    it exists only once it is imported): matrices cost no ~1 s import."""

    def A_of(k):
        sys_k = family(k)
        control = sys.modules.get("control")
        if control is not None and isinstance(sys_k, control.LTI):
            if not sys_k.isdtime(strict=True):
                raise ValueError(
                    f"family({k!r}) must be discrete-time (dt > 0), got dt={sys_k.dt!r}")
            return np.asarray(control.ss(sys_k).A, dtype=float), (
                1.0 if sys_k.dt is True else float(sys_k.dt))
        A = np.asarray(sys_k, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(
                f"family({k!r}) must return a square matrix or a python-control "
                f"system, got shape {A.shape}")
        return A, dt

    if isinstance(family, tuple) and len(family) == 2:
        A0, A1 = (np.asarray(x, dtype=float) for x in family)
        if A0.shape != A1.shape or A0.ndim != 2 or A0.shape[0] != A0.shape[1]:
            raise ValueError(
                f"family=(A0, A1) must be two square matrices of one shape, got "
                f"{A0.shape} and {A1.shape}")
        fdt = dt
    elif callable(family):
        (A0, fdt), (Ak, _) = A_of(0.0), A_of(1.0)
        A1 = Ak - A0
        for k in (-0.7, 2.3):
            Ak, _ = A_of(k)
            scale = max(1.0, float(np.max(np.abs(A0))), float(np.max(np.abs(A1))) * abs(k))
            if Ak.shape != A0.shape or np.max(np.abs(Ak - A0 - k * A1)) > 1e-9 * scale:
                raise ValueError(
                    "family(k) is not affine in k (checked at k = -0.7, 0, 1, 2.3); "
                    "write the gain as feedback of a loop and use loop_gain_intervals")
    else:
        raise TypeError(
            f"family must be a callable k -> system/matrix or a pair (A0, A1), got "
            f"{type(family).__name__}")
    if not (np.all(np.isfinite(A0)) and np.all(np.isfinite(A1))):
        raise ValueError("family has non-finite matrices")
    if A0.shape[0] > _MAX_FAMILY_ORDER:
        raise ValueError(
            f"family has order {A0.shape[0]}; at most {_MAX_FAMILY_ORDER} states are "
            f"accepted (the crossing problem has size 2 n^2)")
    if not (isinstance(fdt, (int, float)) and fdt > 0 and math.isfinite(fdt)):
        raise ValueError(f"dt must be a positive sampling time (s), got {fdt!r}")
    return A0, A1, float(fdt)


def family_gain_intervals(family, bounds=(0.0, math.inf), *, dt=1.0):
    r"""Exact stable set of a gain entering a state-space family affinely.

    For ``A(k) = A0 + k A1`` of any rank, a root on the unit circle at
    ``e^{jw}`` comes with its conjugate ``e^{-jw} = 1/e^{jw}`` (a real
    matrix), so ``A(k) \otimes A(k)`` has the eigenvalue 1:

    .. math::

        \det\big((A_0 \otimes A_0 - I) + k (A_0 \otimes A_1 + A_1 \otimes A_0)
        + k^2 (A_1 \otimes A_1)\big) = 0,

    a quadratic eigenvalue problem in ``k`` (Stephanos' theorem) solved by QZ
    on its companion linearisation.  Its real eigenvalues contain every
    crossing gain (and spurious ones, where two eigenvalues off the circle
    have product 1: harmless extra candidates).  Each sub-interval between
    candidates is decided at an interior point by eigenvalues (spectral
    radius below ``1 - 1e-10``) and each boundary is located again by brentq
    on ``rho - 1``.

    Parameters
    ----------
    family : callable or (A0, A1)
        ``family(k)`` returning a discrete-time python-control system (its
        ``A`` is used) or a square matrix, affine in ``k`` (checked at four
        gains); or the pair ``(A0, A1)``.
    bounds : (float, float), optional
        Range of ``k``, ``-inf < lo < hi <= inf``.
    dt : float, optional
        Sampling time (s) when the family gives matrices (default 1).

    Returns
    -------
    StableSet
        ``parameter = "k"``, ``method = "kronecker"``; frequencies of the
        crossings in rad/s.

    Raises
    ------
    TypeError, ValueError
        For a family that is not affine, not square, larger than 24 states,
        or bounds that are not an interval.

    Examples
    --------
    ``A(k) = [[0, 1], [-k, 1]]`` has ``z^2 - z + k``: stable for ``0 < k < 1``
    (Jury; the pair crosses at ``e^{+-j pi/3}`` at ``k = 1``).

    >>> s = family_gain_intervals((np.array([[0.0, 1.0], [0.0, 1.0]]),
    ...                            np.array([[0.0, 0.0], [-1.0, 0.0]])))
    >>> [(round(lo, 12), round(hi, 12)) for lo, hi in s.intervals]
    [(0.0, 1.0)]
    """
    from scipy.linalg import eigvals

    A0, A1, dt = _family_matrices(family, dt)
    lo, hi = _check_bounds(bounds)
    n = A0.shape[0]
    eye = np.eye(n * n)
    K0 = np.kron(A0, A0) - eye
    K1 = np.kron(A0, A1) + np.kron(A1, A0)
    K2 = np.kron(A1, A1)
    m = n * n
    # companion linearisation of K0 + k K1 + k^2 K2: [[0, I], [-K0, -K1]] - k [[I, 0], [0, K2]]
    Mbig = np.block([[np.zeros((m, m)), np.eye(m)], [-K0, -K1]])
    Ebig = np.block([[np.eye(m), np.zeros((m, m))], [np.zeros((m, m)), K2]])
    with np.errstate(all="ignore"):
        lam = eigvals(Mbig, Ebig) if m else np.zeros(0)
    lam = lam[np.isfinite(lam)]
    # near-multiple crossings make the QZ eigenvalues ill-conditioned (a near
    # double root of A(k) on the circle is a near quadruple eigenvalue of the
    # Kronecker product: errors ~ eps^(1/4)); extra candidates are harmless,
    # every boundary is located again by brentq
    real = lam[np.abs(lam.imag) <= 1e-3 * np.maximum(1.0, np.abs(lam))].real
    # the K0 = 0 direction (k = 0 where A0 has a root on the circle) is covered:
    # 0 is always a candidate when it lies inside the range
    cand = sorted({float(x) for x in real if lo < x and (x < hi if math.isfinite(hi) else True)}
                  | ({0.0} if lo < 0.0 < hi else set()))

    def rho(k):
        k = np.atleast_1d(np.asarray(k, dtype=float))
        if n == 0:
            return np.zeros(k.shape)
        return _spectral_radius(A0[None] + k[:, None, None] * A1[None])

    scale = max(1.0, abs(lo), abs(hi) if math.isfinite(hi) else 1.0)
    pieces, closed, diffs, unproved = _assemble_proved(cand, lo, hi, rho, scale,
                                                       lambda k: A0 + k * A1)
    crossings = []
    for b in sorted({e for p in pieces for e in p if e not in (lo, hi)}):
        lam_b = np.linalg.eigvals(A0 + b * A1)
        zc = lam_b[np.argmax(np.abs(lam_b))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=b, frequency=abs(np.angle(zc)) / dt, z=zc,
                                  boundary=True))
    bad = _unresolved(lambda k: A0 + k * A1, pieces, lo, hi, scale)
    note = _NOTE if bad is None else _resolution_note(bad) + _NOTE
    # the points of the pieces _assemble_proved could not prove (audit12)
    note = _unproved_note(unproved) + note
    if any(u[2] != "range end" for u in unproved):
        bad = bad or "unproved"
    if not isinstance(family, tuple):  # a callable: its affinity is sampled (audit10)
        note += ("; family(k) read as A(0) + k (A(1) - A(0)), its affinity checked at k = "
                 "-0.7 and 2.3 only: the set is exact for that affine family")
    return StableSet(parameter="k", intervals=tuple(pieces), method="kronecker",
                     tolerance=_TOL, crossings=tuple(sorted(crossings, key=lambda c: c.value)),
                     bounds=(lo, hi), dt=dt, design={"family": repr(family)},
                     closed=tuple(closed), certified=bad is None,
                     note=note,
                     confirm_max_diff=max(diffs) if diffs else math.nan)


@dataclass(frozen=True)
class FamilyCertificate:
    """Robust stability certificate of a user's family ``A(theta)`` over a box.

    Attributes
    ----------
    status : {"certified", "infeasible", "unverified"}
        Only ``"certified"`` means stable (the numpy check of the solver's
        point passed, see :class:`analysis.lmi.LyapunovCertificate`).
    certificate : analysis.lmi.LyapunovCertificate
        The SDP result on the polytope's vertices.
    polytope : analysis.lmi.BernsteinPolytope
        Vertices (Bernstein control points), box, degrees, fit error and the
        remainder bound carried as a norm-bounded perturbation.
    dt : float
        Sampling time (s).
    """

    status: str
    certificate: object
    polytope: object
    dt: float
    #: True when the caller declared the family's degrees
    #: (:func:`certify_family`'s ``degrees``); False: found from samples.
    declared: bool = False

    @property
    def certified(self):
        """True only for a verified certificate."""
        return self.status == "certified"

    @property
    def proof(self):
        """``"lmi"`` when the claim is proved: a family polynomial of the
        degrees its caller declared (``degrees=``), whose Bernstein hull
        contains it exactly; ``"numerical enclosure"`` when the family is
        not polynomial in the parameters (the hull plus a remainder
        estimated from samples) or its degrees were only found from samples
        (a family that departs from a polynomial between the sample points,
        e.g. a narrow bump, is taken for one); None when not certified."""
        if not self.certified:
            return None
        return "lmi" if self.polytope.polynomial and self.declared else "numerical enclosure"

    @property
    def claim(self):
        """One sentence: what a ``"certified"`` status states, and under which
        assumption on the time variation."""
        box = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in zip(
            self.polytope.names, self.polytope.lower, self.polytope.upper))
        hull = ("" if self.polytope.polynomial and self.declared else
                " (polynomial degrees found from samples, not declared: a numerical "
                "enclosure, not a proof)" if self.polytope.polynomial else
                f" (Bernstein approximation plus a sampled remainder bound "
                f"{self.polytope.remainder:.2g}: a numerical enclosure, not a proof)")
        return (f"x[k+1] = A(theta[k]) x[k] is exponentially stable for every "
                f"sequence theta[k] with {box or 'fixed parameters'}, changing "
                f"arbitrarily at every sample{hull}")

    def to_dict(self):
        """JSON-ready summary."""
        return {"status": self.status, "certified": self.certified, "proof": self.proof,
                "degrees_declared": self.declared, "claim": self.claim, "formulation": self.certificate.formulation,
                "dt": self.dt, "vertices": int(self.certificate.n_vertices),
                "contraction": (None if not math.isfinite(self.certificate.contraction)
                                else float(self.certificate.contraction))}


def certify_family(family, box, *, formulation="common", dt=1.0, max_degree=3,
                   solver="CLARABEL", margin=1e-7, degrees=None):
    """LMI certificate of a user's parameter-dependent family over a box.

    The family is enclosed in the convex hull of its Bernstein control points
    (:func:`analysis.lmi.bernstein_polytope`; exact for a polynomial family,
    else plus a sampled remainder) and a common quadratic or poly-quadratic
    (Daafouz-Bernussou) Lyapunov function is sought for that hull
    (:func:`analysis.lmi.common_lyapunov`, :func:`analysis.lmi.poly_lyapunov`),
    then checked with numpy.  Either certifies stability for parameters that
    change *arbitrarily at every sample* inside the box
    (:attr:`FamilyCertificate.claim`).

    Parameters
    ----------
    family : callable
        ``family(**theta)`` with one keyword per box entry, returning a square
        matrix or a discrete-time python-control system (its ``A``).
    box : dict
        ``name -> (lo, hi)``, at least one entry, ``lo <= hi`` finite.
    formulation : {"common", "poly"}, optional
    dt : float, optional
        Sampling time (s) when the family gives matrices.
    max_degree : int, optional
        Largest polynomial degree tried per parameter (1 to 6).
    solver, margin
        As for :func:`analysis.lmi.common_lyapunov`.
    degrees : dict, optional
        ``name -> degree`` (integer, 0 to 6) of a family polynomial in
        each parameter by construction.  Only then is the claim a proof
        (``proof == "lmi"``): the degrees of a callable can otherwise only
        be found from samples (a family ``0.5 + 0.7 exp(-((t - 0.37) /
        1e-6)^2)`` is constant at every sample point and unstable at ``t =
        0.37``), and the result says ``"numerical enclosure"``.  A family
        that does not reproduce its declared degrees on the sample raises
        RuntimeError.

    Returns
    -------
    FamilyCertificate

    Examples
    --------
    ``x+ = [[0.5, theta], [0, 0.5]] x`` with ``|theta| <= 0.3``: certified
    (``P = diag(1, p)`` works for large ``p``); affine in ``theta``, as
    declared.

    >>> r = certify_family(lambda theta: [[0.5, theta], [0.0, 0.5]],
    ...                    {"theta": (-0.3, 0.3)}, degrees={"theta": 1})
    >>> r.status, r.proof
    ('certified', 'lmi')
    >>> certify_family(lambda theta: [[0.5, theta], [0.0, 0.5]],
    ...                {"theta": (-0.3, 0.3)}).proof
    'numerical enclosure'
    """
    import control

    from .lmi import bernstein_polytope, common_lyapunov, poly_lyapunov

    if not isinstance(box, dict) or not box:
        raise ValueError(f"box must be a non-empty dict name -> (lo, hi), got {box!r}")
    names = tuple(box)
    try:
        lower = [float(box[k][0]) for k in names]
        upper = [float(box[k][1]) for k in names]
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"box values must be pairs (lo, hi) of numbers, got {box!r}") from None
    for k, a, b in zip(names, lower, upper):
        if not (math.isfinite(a) and math.isfinite(b) and a <= b):
            raise ValueError(f"box[{k!r}] must satisfy finite lo <= hi, got ({a!r}, {b!r})")
    if formulation not in ("common", "poly"):
        raise ValueError(f"formulation must be 'common' or 'poly', got {formulation!r}")
    if isinstance(max_degree, bool) or not isinstance(max_degree, int) or not 1 <= max_degree <= 6:
        raise ValueError(f"max_degree must be an integer in [1, 6], got {max_degree!r}")
    if not callable(family):
        raise TypeError(f"family must be callable, got {type(family).__name__}")
    deg = None
    if degrees is not None:
        if not isinstance(degrees, dict) or set(degrees) != set(names) or any(
                isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 6
                for v in degrees.values()):
            raise ValueError(f"degrees must be a dict with an integer in [0, 6] for each of "
                             f"{list(names)}, got {degrees!r}")
        deg = [degrees[k] for k in names]
    fdt = [dt]

    def one(theta_row):
        sys = family(**dict(zip(names, (float(x) for x in theta_row))))
        if isinstance(sys, control.LTI):
            if not sys.isdtime(strict=True):
                raise ValueError(f"family(...) must be discrete-time, got dt={sys.dt!r}")
            fdt[0] = 1.0 if sys.dt is True else float(sys.dt)
            return np.asarray(control.ss(sys).A, dtype=float)
        return np.asarray(sys, dtype=float)

    def fun(theta):
        return np.stack([one(row) for row in np.atleast_2d(theta)])

    poly = bernstein_polytope(fun, names, lower, upper, max_degree=max_degree, degrees=deg)
    solve = common_lyapunov if formulation == "common" else poly_lyapunov
    cert = solve(poly.vertices, solver=solver, margin=margin, perturbation=poly.remainder)
    return FamilyCertificate(status=cert.status, certificate=cert, polytope=poly, dt=fdt[0],
                             declared=deg is not None)
