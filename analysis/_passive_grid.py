"""Sampled circle condition of the hand port (the grid cross-check).

The decision of :mod:`analysis.passivity` is exact (:mod:`analysis.kyp`);
these helpers evaluate ``lambda_min(He Y + b Y^H Y)`` on a frequency grid
with a bounded refinement, the cross-check and the fallback where the
pencil is singular.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = []

def _lam(port, theta, b=0.0):
    """``lambda_min(He Y + b Y^H Y)`` per theta."""
    Y = port.response(theta)
    Yh = np.conj(np.swapaxes(Y, -1, -2))
    return np.linalg.eigvalsh(0.5 * (Y + Yh) + b * (Yh @ Y))[:, 0]


def _margin_curve(port, theta, b=0.0):
    """``lambda_min(He Y + b Y^H Y)`` and the damping needed,
    ``-lambda_min(He Y^{-1})`` (inf where ``cond Y >= 1e8``), per theta."""
    Y = port.response(theta)
    lam = _lam(port, theta, b)
    need = np.full(theta.shape, math.inf)
    if port.D.shape[0] == 1:
        y = Y[:, 0, 0]
        nz = np.abs(y) > 0
        need[nz] = -(1.0 / y[nz]).real
        return lam, need
    cond = np.linalg.cond(Y)
    ok = cond < 1e8
    if np.any(ok):
        Yi = np.linalg.inv(Y[ok])
        Hi = 0.5 * (Yi + np.conj(np.swapaxes(Yi, -1, -2)))
        need[ok] = -np.linalg.eigvalsh(Hi)[:, 0]
    return lam, need


def _refined_max(f, theta, values):
    """Largest of ``values`` refined by a bounded scalar search around the
    best few grid points."""
    from scipy.optimize import minimize_scalar

    best = float(np.max(values))
    if not np.isfinite(best):
        return best
    idx = np.argsort(values)[-5:]
    step = theta[1] - theta[0]
    for i in idx:
        lo, hi = max(1e-9, theta[i] - step), min(math.pi, theta[i] + step)
        if hi <= lo:
            continue
        r = minimize_scalar(lambda t: -f(t), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-12 * max(1.0, hi)})
        best = max(best, -float(r.fun))
    return best



#: Tolerance of the circle condition: ``lambda_min(He Y + b Y^H Y) >=
#: -LAMBDA_TOL * max ||Y||`` (the lossless directions, e.g. the fixture's
#: spring at DC, sit at 0 up to rounding).
LAMBDA_TOL = 1e-10


def _circle_ok(port, b, theta):
    """``(holds, lam)``: the circle condition at damping ``b`` on the grid
    and at refined minima of ``lambda_min``."""
    lam = _lam(port, theta, b)
    scale = float(np.max(np.linalg.norm(port.response(theta[::max(1, theta.size // 64)]),
                                        ord=2, axis=(1, 2))))

    def neg_lam(t):
        return -float(_lam(port, np.array([t]), b)[0])

    worst = -_refined_max(neg_lam, theta, -lam)
    return bool(worst >= -LAMBDA_TOL * scale), lam


def _damping_margin(port, theta, Y=None):
    """Smallest ``b`` (any sign) with ``He Y + b Y^H Y >= -tol`` at every
    grid frequency, by bisection (the left side grows with ``b``: ``Y^H Y
    >= 0``); the inverse-based ``max -lambda_min(He Y^{-1})`` is its value
    where ``Y`` is well conditioned, and is the starting guess."""
    if Y is None:
        Y = port.response(theta)
    Yh = np.conj(np.swapaxes(Y, -1, -2))
    He, YY = 0.5 * (Y + Yh), Yh @ Y
    norm = float(np.max(np.linalg.norm(Y, ord=2, axis=(1, 2))))
    tol = LAMBDA_TOL * norm

    def holds(b):
        return bool(np.min(np.linalg.eigvalsh(He + b * YY)[:, 0]) >= -tol)

    s0 = 1.0 / norm
    _, need = _margin_curve(port, theta)
    fin = np.isfinite(need)
    guess = float(np.max(need[fin])) if np.any(fin) else 0.0
    if port.D.shape[0] == 1 and np.all(fin):  # one input: max -Re(1/Y), refined
        def need_at(t):
            return float(_margin_curve(port, np.array([t]))[1][0])
        return _refined_max(need_at, theta, need)
    hi = guess + 1e-6 * s0
    k = 0
    while not holds(hi):
        hi = hi + s0 * 2.0 ** k
        k += 1
        if k > 80:
            return math.inf
    lo = guess - 1e-6 * s0
    k = 0
    while holds(lo):
        lo = lo - s0 * 2.0 ** k
        k += 1
        if k > 80:
            return -math.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if holds(mid) else (mid, hi)
        if hi - lo <= 1e-12 * max(1.0, abs(hi)):
            break
    return float(hi)
