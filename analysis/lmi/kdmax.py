"""The largest ``k_d`` certified over a parameter box, by bisection.

:func:`certified_kd_max` bisects :func:`~analysis.lmi.certify_box` on
``k_d`` below the frozen-parameter bound, and returns a
:class:`CertifiedKdMax` with every step's status.
"""

from __future__ import annotations

import itertools
import numbers
from dataclasses import dataclass

from .box import (RobustCertificate, _check_box, _check_time_variation, _design_keywords,
                  _frame_assumption, _require_box, _solver_for, _time_variation_dt, certify_box,
                  plant_polytope)
from .check import check_lyapunov

__all__ = ["CertifiedKdMax", "certified_kd_max"]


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
        every certified ``k_d`` lies in it.  Only the search interval: a
        corner's set may be NOT certified (:attr:`frozen_certified`), which
        never makes ``k_d_max`` so (each step has its own certificate).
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
    note : str
        Why steps were refused although the SDP passed (the cone's rotation
        factors rounded beyond the check's allowance: every such step is
        ``"unverified"``, :func:`analysis.lmi.certify_box`), else ``""``.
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
    note: str = ""
    #: True when every corner's stable set behind :attr:`frozen_bound` is
    #: certified (None: ``k_d_range`` was given instead).
    frozen_certified: bool | None = None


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
    cert = True
    for corner in itertools.product(*(box[n] for n in names)):
        res = stable_kd_intervals(task, user, **kw,
                                  **dict(zip(names, corner)))
        cert = cert and bool(res.certified)
        if not res.intervals:
            return (0.0, 0.0), cert
        plo, phi = res.intervals[0]
        lo, hi = max(lo, float(plo)), min(hi, float(phi))
    return ((lo, hi) if lo < hi else (lo, lo)), cert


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
    frozen_cert = None
    if k_d_range is None:
        _require_box(box)
        bound, frozen_cert = _frozen_bound(task, user, box, kw)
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

    notes = []

    def certify(k_d):
        from types import SimpleNamespace

        from .bernstein import NotApproximated

        try:
            res = certify_box(task, user, k_d=k_d, box=box,
                              formulation=formulation, solver=solver,
                              margin=margin, time_variation=time_variation, **kw)
        except NotApproximated as exc:  # no family at this k_d: NOT certified (audit9)
            res = SimpleNamespace(status="unverified", certified=False,
                                  note=f"NOT certified at k_d={k_d:.10g}: {exc}")
        if res.note and res.note not in notes:
            notes.append(res.note)
        return res

    if time_variation == "tick":
        variation, assumed = "tick-wise", "none"
    else:
        variation = _time_variation_dt(task, user, kw)[0]
        assumed = _frame_assumption(task, user, kw)
    if hi <= lo:
        return CertifiedKdMax(task, user, None, hi, float(k_d_tol), bound,
                              formulation, (), None, variation, assumed,
                              frozen_certified=frozen_cert)
    best, upper, best_res, steps = _bisect_certified(
        certify, lo, hi, tol=float(k_d_tol), n_scan=int(n_scan))
    if best is not None:
        # re-verify the final certificate on freshly evaluated vertices
        if time_variation == "tick":
            from ..tickwise import check_periodic, tick_family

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
        variation_assumption=assumed, note="; ".join(notes),
        frozen_certified=frozen_cert,
    )
