r"""Gain maps: stability and convergence over two design parameters.

:func:`gain_map` evaluates the linearised closed loop of
:func:`symbolic.closed_loop` on a 2-D grid of any two of

======================  ==========================  =====================
keyword                 meaning                     unit
======================  ==========================  =====================
``k_d``                 closed-loop gain, eq. (11)  1
``force``               user force (torque)         N (path), N m (rcm)
``c_tau``               non-preferred compliance    1
``servo_period``        servo period ``T``          s
``servo_delay``         servo delay                 s (whole ticks)
``sensor_latency``      sensor latency              s (whole frames)
``human_gain``          operator gain ``K_h``       N/m (path), N m/rad
``human_delay``         operator delay              s (whole ticks)
======================  ==========================  =====================

with every other keyword fixed (default: :func:`models.params.paper_design`).
Each cell gets the spectral radius ``rho`` of the (lifted) closed-loop
matrix, whether it is asymptotically stable (``rho < 1``), and the
convergence time

.. math::  t_{100} = \Delta t \, \frac{\ln 100}{-\ln \rho},

the time for the error envelope to fall by a factor of 100 (``Delta t`` the
model step: the sensor period, which is the servo period when ``N = 1``;
``inf`` where ``rho >= 1``, 0 where ``rho = 0``).  The exact stable pieces
in the ``y`` parameter at every ``x`` value (the stability boundary) come
from :mod:`analysis.stability` (D-decomposition, exact to its stated
tolerance), independently of the grid.

Evaluation
----------
Cells are evaluated in batches (chunks of ``chunk_cells``), never one
python-control object per cell, by one of two methods
(:func:`loop_spectral_radius`):

``"eigvals"``
    :func:`symbolic.plant_arrays` builds the stacked closed-loop matrices
    ``A`` (chunk, n, n) from the continuous keywords as broadcasting arrays;
    :func:`numpy.linalg.eigvals` of the stack gives ``rho`` point by point.
``"polynomial"``
    :func:`symbolic.characteristic_coefficients` gives the exact
    (closed-form, structural) characteristic polynomial of every cell, and
    ``rho`` is *certified* to ``1e-9 max(1, rho)``:

    * one-parameter groups (``c(b) = c0 + b r`` for the core coefficients,
      checked; e.g. force and ``k_d`` enter only through ``b = T a``):
      **dominant-root route**.  A small table of exact companion eigenvalues
      over ``asinh(b)`` (refined where needed) gives each cell a warm start
      for its dominant root only; 3 Newton steps (complex Horner); the
      Newton inclusion disc bounds that root; a Schur-Cohn (Marden) root
      count, certified over a whole ``b``-interval of the table in affine
      arithmetic with rounding bounds (or, failing that, for the cell
      alone), proves that no other root lies outside a circle between it
      and the next root;
    * other groups (two parameters moving two coefficients, or a core
      degree above 16, such as the 47-state human delay line): **all-roots
      route**, every root polished by Newton's method from exact roots on a
      coarse sub-grid (every 8th cell along each axis) and certified by
      disjoint inclusion discs.

    Cells that do not certify (at a double dominant root, or exactly at a
    switch between two roots of equal modulus) fall back to companion
    eigenvalues, counted in ``GainMap.method``.  Tested against
    ``"eigvals"`` and 40-digit roots.

``"auto"`` takes the polynomial route where the closed form exists (sensor
at the servo rate, or the perfect user), else eigvals: the human user with
the sensor slower than the servo (the paper's path task, 47 lifted states)
has no closed form and stays on eigvals.  The exact stable set comes from
:mod:`analysis.stability`, not from the grid.

Memory: the per-chunk stacks are capped (~64 MB of matrices, ~8 MB per
root array, coefficients kept between the two passes of the polynomial
route up to 64 MB), the outputs of a 1000 x 1000 map are 25 MB; the peak
traced memory of a 1000 x 1000 map is ~95 MB (``scripts/bench.py``).  The timing
keywords fix the model structure (its state dimension) and are scalars of
:func:`symbolic.plant_arrays`; a map with a timing axis is evaluated as one
batched group per value of that axis.

Timing axes
-----------
* ``servo_delay``, ``human_delay`` and ``sensor_latency`` are whole
  multiples of the servo period (sensor period for the latency).  The axis
  ``(name, lo, hi, n)`` is snapped to whole ticks: ``n`` values evenly
  spaced in ticks over the whole ticks in ``[lo, hi]``, duplicates removed,
  so the axis may have fewer than ``n`` values; ``GainMap.x``/``y`` hold the
  values actually used.
* ``servo_period`` as an axis keeps every delay as a fixed number of ticks
  (``d``, ``N``, ``L``, ``d_h`` counted at the fixed servo period): the whole
  digital timing scales with ``T``.  Holding delays fixed in seconds instead
  would make them fractional numbers of ticks at almost every ``T``, which
  the tick model does not represent.  It cannot be combined with a delay
  axis.

Examples
--------
The perfect user on the path task without delays, ``N = 1``: the loop is
``e[k+1] = (1 - T a) e[k]``, stable for ``T a < 2`` (canonical model), i.e.
``k_d < G/(1+G)`` with ``G = 2/(T c (1 - c_tau) F s)``.

>>> from analysis.gainmap import gain_map
>>> m = gain_map("path", "perfect", x=("force", 1.0, 3.0, 3),
...              y=("k_d", 0.0, 0.9, 4), servo_delay=0.0,
...              sensor_period=1/300, sensor_latency=0.0)
>>> m.stable.shape, m.x_unit, m.y_unit
((4, 3), 'N', '1')
>>> print(m.stable.astype(int))   # k_d = 0 is marginal (rho = 1)
[[0 0 0]
 [1 1 1]
 [1 1 1]
 [1 0 0]]
"""

from __future__ import annotations

import csv
import io
import json
import math
import numbers
import os
import tempfile
import time
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from models.params import ARM_KEYWORDS, TASKS, USERS, paper_design

__all__ = [
    "AXES",
    "GainMap",
    "gain_map",
    "loop_spectral_radius",
    "convergence_time",
    "parameter_unit",
    "plot_gain_map",
    "save_gain_map",
    "make_gain_map_files",
]

#: Parameters that can be a map axis.
AXES = ("k_d", "force", "c_tau", "servo_period", "servo_delay",
        "sensor_latency", "human_gain", "human_delay")

#: Every keyword of the canonical model besides task and user.
_KEYWORDS = ("c", "c_tau", "k_d", "force", "servo_period", "servo_delay",
             "sensor_period", "sensor_latency", "human_gain", "human_delay",
             "error_scale") + ARM_KEYWORDS

#: Keywords that fix the structure of the linear model (scalars).
_TIMING = ("servo_period", "servo_delay", "sensor_period", "sensor_latency",
           "human_delay")

# Domain of each axis: (lo, lo_closed, hi, hi_closed).
_DOMAIN = {
    "k_d": (0.0, True, 1.0, False),
    "force": (0.0, False, math.inf, False),
    "c_tau": (0.0, True, 1.0, True),
    "servo_period": (0.0, False, math.inf, False),
    "servo_delay": (0.0, True, math.inf, False),
    "sensor_latency": (0.0, True, math.inf, False),
    "human_gain": (0.0, True, math.inf, False),
    "human_delay": (0.0, True, math.inf, False),
}

#: Largest stacked-matrix chunk (bytes) before ``chunk_cells`` is capped.
_CHUNK_BYTES = 64 * 2**20

_LN100 = math.log(100.0)


def parameter_unit(name, task):
    """SI unit of a keyword for a task, as a short string.

    Examples
    --------
    >>> parameter_unit("force", "rcm"), parameter_unit("human_gain", "path")
    ('N m', 'N/m')
    """
    units = {
        "k_d": "1", "c_tau": "1", "servo_period": "s", "servo_delay": "s",
        "sensor_period": "s", "sensor_latency": "s", "human_delay": "s",
        "force": "N m" if task == "rcm" else "N",
        "human_gain": "N m/rad" if task == "rcm" else "N/m",
        "c": "rad/(N m s)" if task == "rcm" else "m/(N s)",
        "error_scale": "1/rad" if task == "rcm" else "1/m",
    }
    if name not in units:
        raise ValueError(f"name={name!r} is not one of {', '.join(units)}")
    return units[name]


def convergence_time(rho, step):
    r"""Time for the error envelope to fall by 100 (s).

    ``t = step * ln(100) / (-ln rho)`` for ``0 < rho < 1``; 0 for
    ``rho = 0``; ``inf`` for ``rho >= 1``.

    Parameters
    ----------
    rho : array_like
        Spectral radius per model step (1).
    step : array_like
        Model step (s), broadcasting with ``rho``.

    Examples
    --------
    >>> round(float(convergence_time(0.1, 0.01)), 12)   # two steps of 10 ms
    0.02
    >>> float(convergence_time(1.2, 0.01))
    inf
    """
    rho = np.asarray(rho, dtype=float)
    step = np.asarray(step, dtype=float)
    rho_b, step_b = np.broadcast_arrays(rho, step)
    out = np.full(rho_b.shape, np.inf)
    conv = (rho_b > 0) & (rho_b < 1)
    out[conv] = step_b[conv] * _LN100 / -np.log(rho_b[conv])
    out[rho_b == 0] = 0.0
    return out if out.ndim else out[()]


# ------------------------------------------------------------------ engine
def _plant_arrays(task, user, **kw):
    from symbolic.plants import plant_arrays

    return plant_arrays(task, user, kind="closed", **kw)


def _radius_of_stack(A):
    """Spectral radius of a stack ``(m, n, n)`` by batched eigenvalues."""
    if A.shape[-1] == 0:
        return np.zeros(A.shape[:-2])
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


def _chunk_for(n_states, chunk_cells):
    cap = max(1, _CHUNK_BYTES // (8 * max(1, n_states) ** 2 * 3))
    return int(max(1, min(chunk_cells, cap)))


def _resolve(task, user, fixed):
    """Defaults from the paper with ``fixed`` applied; unknown -> TypeError."""
    if task not in TASKS:
        raise ValueError(f"task={task!r} is not one of {TASKS}")
    if user not in USERS:
        raise ValueError(f"user={user!r} is not one of {USERS}")
    unknown = sorted(set(fixed) - set(_KEYWORDS))
    if unknown:
        raise TypeError(
            f"unexpected keyword argument {unknown[0]!r}; allowed: {', '.join(_KEYWORDS)}"
        )
    params = paper_design(task, user)
    params.update(fixed)
    return params


# ------------------------------------------------------ certified roots
#: Coarse-grid stride of the warm start (every s-th point along each axis).
_COARSE_STRIDE = 8

#: Newton iterations before a cell falls back to eigenvalues.
_NEWTON_MAX_ITER = 10

#: Absolute tolerance of the certified spectral radius (per unit of rho).
_RHO_TOL = 1e-9

#: Smallest state dimension for which ``method="auto"`` takes the polynomial
#: route.  Measured on the 2-core machine (200 x 200 maps, warm caches, CPU
#: time): the dominant-root route against eigvals is 1.5x faster at 1 state,
#: 3x at 2 (13 against 41 ms), 24x at 6 (11 against 260 ms), 20x at 11;
#: the all-roots route as fast as eigvals at 3 states, 2x faster at 5 and
#: 11x at 47 (1.7 against 18.6 s).
_POLY_MIN_STATES = 1

#: Largest complex root array per chunk (bytes) in the polynomial path.
_ROOT_BYTES = 8 * 2**20


def _companion_roots(cvals, cols, nd):
    """Roots of monic core polynomials by batched companion eigenvalues."""
    m = cvals.shape[0]
    C = np.zeros((m, nd, nd))
    C[:, 0, cols[1:] - 1] = -cvals[:, 1:]
    if nd > 1:
        i = np.arange(1, nd)
        C[:, i, i - 1] = 1.0
    return np.linalg.eigvals(C)


def _ipow(z, k, cache):
    """``z**k`` for an integer ``k >= 1`` by squaring (cached per call)."""
    if k in cache:
        return cache[k]
    if k == 1:
        out = z
    elif k % 2 == 0:
        h = _ipow(z, k // 2, cache)
        out = h * h
    else:
        out = _ipow(z, k - 1, cache) * z
    cache[k] = out
    return out


def _p_and_dp(z, cvals, exps):
    """Sparse Horner evaluation of ``p(z)`` and ``p'(z)``.

    ``cvals`` (m, t) the nonzero coefficients (first = 1, monic) at
    descending exponents ``exps`` (last 0); ``z`` (m, k).
    """
    cache = {}
    acc = accd = None  # 1 and 0: the leading (monic) term
    for j in range(1, len(exps)):
        g = int(exps[j - 1] - exps[j])
        c = cvals[:, j, None]
        if acc is None:  # first step: acc = z^g + c, accd = g z^(g-1)
            if g == 1:
                accd = np.ones_like(z)
                acc = z + c
            else:
                zg1 = _ipow(z, g - 1, cache)
                accd = g * zg1
                acc = zg1 * z + c
        elif g == 1:
            accd = accd * z + acc
            acc = acc * z + c
        else:
            zg1 = _ipow(z, g - 1, cache)
            zg = zg1 * z
            accd = accd * zg + g * (acc * zg1)
            acc = acc * zg + c
    return acc, accd


def _abs_sum(x, acoef, exps):
    """``sum_k |c_k| x^k`` for ``x >= 0`` (real sparse Horner)."""
    cache = {}
    acc = None
    for j in range(1, len(exps)):
        g = int(exps[j - 1] - exps[j])
        xg = x if g == 1 else _ipow(x, g, cache)
        acc = (xg if acc is None else acc * xg) + acoef[:, j, None]
    return acc


def _certified_radius(cvals, exps, nd, z0, sep0, tol=_RHO_TOL):
    """Spectral radius of monic polynomials by certified Newton polishing.

    Every root is polished from its warm start ``z0`` (m, nd) by Newton's
    method.  For any ``z``, the disc ``|w - z| <= nd |p(z)/p'(z)|`` holds at
    least one root (``p'/p = sum 1/(z - r_i)``); when the ``nd`` discs are
    pairwise disjoint they hold exactly one root each, i.e. every root.
    Disjointness is checked against the warm start: with
    ``eta = max_i(|z_i - z0_i| + r_i)`` the discs lie in balls of radius
    ``eta`` about the distinct points ``z0_i``, disjoint when
    ``2 eta < min_{i != j} |z0_i - z0_j|``.

    ``sep0`` (m,) is that minimum separation of the warm start.  The disc
    radii include a rounding bound of the evaluation,
    ``nd * gamma * sum_k |c_k| |z|^k / |p'(z)|`` with
    ``gamma = 10 (nd + 1) eps`` (the Horner error bound, with slack for
    complex arithmetic and the rounding of the coefficients).

    Returns
    -------
    rho : ndarray (m,)
        ``max |z|`` after polishing.
    ok : ndarray of bool (m,)
        Certified: discs disjoint and ``|rho - rho_true| <= tol max(1, rho)``.
    """
    m = z0.shape[0]
    zout = np.array(z0, dtype=complex)
    cen = zout.copy()
    rad = np.full(zout.shape, np.inf)
    adp = np.zeros(zout.shape)
    # tolerance scale from the warm start (the final check uses the result)
    with np.errstate(all="ignore"):
        thr = tol * np.maximum(1.0, np.max(np.abs(zout), axis=1))
    idx = np.arange(m)
    za, ca = zout, cvals
    for _ in range(_NEWTON_MAX_ITER):
        if idx.size == 0:
            break
        with np.errstate(all="ignore"):  # diverging points are caught below
            p, dp = _p_and_dp(za, ca, exps)
            step = p / dp
            astep = np.abs(step)
            e = np.max(astep, axis=1)  # nan or inf where not finite
            finite = np.isfinite(e)
            done = ~finite | (2.0 * nd * e <= thr[idx])
            znew = za - step
        if np.any(done):
            di = idx[done]
            cen[di] = za[done]
            rad[di] = np.where(finite[done, None], nd * astep[done], np.inf)
            adp[di] = np.abs(dp[done])
            zout[di] = znew[done]
            keep = ~done
            idx = idx[keep]
            za, ca = znew[keep], ca[keep]
        else:
            za = znew
    if idx.size:  # not converged: fall back
        zout[idx] = za
        rad[idx] = np.inf
    # rounding bound of the evaluation at the final centres
    gamma = 10.0 * (nd + 1) * np.finfo(float).eps
    with np.errstate(all="ignore"):
        bound = _abs_sum(np.abs(cen), np.abs(cvals), exps)
        rad = rad + nd * gamma * bound / adp
    rad[~np.isfinite(rad)] = np.inf
    with np.errstate(all="ignore"):
        rho = np.max(np.abs(zout), axis=1)
    err = 2.0 * np.max(rad, axis=1)
    ok = np.isfinite(err) & (err <= tol * np.maximum(1.0, rho))
    if nd > 1:
        eta = np.max(np.abs(cen - z0) + rad, axis=1)
        ok &= 2.0 * eta < sep0
    return rho, ok


def _min_separation(roots):
    """Smallest distance between two roots of each row (m, k) -> (m,)."""
    k = roots.shape[-1]
    if k < 2:
        return np.full(roots.shape[0], np.inf)
    d = np.abs(roots[:, :, None] - roots[:, None, :])
    d[:, np.arange(k), np.arange(k)] = np.inf
    return d.min(axis=(1, 2))


def _coefficients(task, user, timing, params):
    from symbolic.plants import characteristic_coefficients

    return characteristic_coefficients(task, user, method="structure", **timing, **params)


def _has_closed_form(task, user, timing, cont):
    """True when symbolic gives exact structural characteristic coefficients."""
    try:
        _coefficients(task, user, timing,
                      {k: v.ravel()[:1] if v.ndim else v for k, v in cont.items()})
    except ValueError as exc:
        if "method='structure'" in str(exc):
            return False
        raise
    return True


def _slices(n, chunk):
    return [slice(i, min(i + chunk, n)) for i in range(0, n, chunk)]


# ------------------------------------------------ certified dominant root
#: Largest core degree of the dominant-root route; above it the rounding
#: bound of the Schur-Cohn recursion grows too fast to certify (measured:
#: the 47-state human delay line certifies no interval) and groups keep the
#: all-roots Newton route.
_DOM_MAX_DEGREE = 16

#: Base intervals of the warm-start table (uniform in asinh(b / b_scale)).
_TABLE_BASE = 64

#: Refinement levels of a base interval whose certificate fails somewhere:
#: it is split into 2**level sub-intervals, level by level in this sequence.
_TABLE_LEVELS = (0, 2, 5)

#: Cells per chunk of the dominant-root route (the working set of one chunk,
#: ~20 complex arrays, stays in cache).
_DOM_CHUNK = 8192

#: Newton steps every cell takes before the first check; cells not yet
#: certified take up to ``_NEWTON_MAX_ITER`` in all.
_DOM_NEWTON = 2

#: Candidate separating radii, as fractions of the way from the largest
#: non-dominant root modulus to the dominant one (see _certify_intervals).
_SEP_FRACTIONS = (0.5, 0.3, 0.7, 0.15, 0.85, 0.4, 0.6)

#: Relative slack of a certified box in ``b`` beyond its interval.
_BOX_SLACK = 1e-12

#: Unit roundoff.
_U = np.finfo(float).eps / 2

#: Coefficients cached between the two passes below this size (bytes).
_CACHE_BYTES = 64 * 2**20


def _sparse_horner(z, cs, exps):
    """``p(z)`` and ``p'(z)`` of a monic sparse polynomial, elementwise.

    ``p(z) = sum_j cs[j] z**exps[j]`` with ``cs[0] = 1`` and ``exps``
    descending (last 0); each ``cs[j]`` is a float (the same in every cell)
    or an array shaped like ``z``.  Works for real ``z`` as well (the
    rounding bound evaluates ``sum |c_j| x**e_j`` with it).
    """
    cache = {}
    acc = accd = None  # accd = None: still the scalar 1 of the leading term
    for j in range(1, len(exps)):
        g = int(exps[j - 1] - exps[j])
        c = cs[j]
        if acc is None:  # acc = z^g + c, accd = g z^(g-1)
            if g == 1:
                acc = z + c
            else:
                zg1 = _ipow(z, g - 1, cache)
                accd = g * zg1
                acc = zg1 * z + c
            continue
        if g == 1:
            accd = (z if accd is None else accd * z) + acc
            acc = acc * z + c
        else:
            zg1 = _ipow(z, g - 1, cache)
            zg = _ipow(z, g, cache)
            accd = (zg if accd is None else accd * zg) + g * (acc * zg1)
            acc = acc * zg + c
    if accd is None:
        accd = np.ones_like(acc)
    return acc, accd


def _schur_cohn_count(X0, X1, R, nd):
    r"""Zeros inside the unit circle, certified over a box of polynomials.

    The box holds the real polynomials ``sum_j (X0[j] + X1[j] t + r_j) w^j``
    for every ``|t| <= 1`` (one parameter shared by all coefficients: affine
    arithmetic) and ``|r_j| <= R[j]``; arrays ``(nd + 1, m)``, ascending
    powers, ``m`` boxes side by side.  The Schur-Cohn recursion
    ``T p = p(0) p - a_n p^*`` (real coefficients, formal degree ``n``,
    then ``n - 1``, ...) is run on the centre and its deviation, the
    nonlinear and rounding terms going into the radius.  The Schur-Cohn
    count (M. Marden, Geometry of Polynomials, 2nd ed. 1966, on the
    Schur-Cohn algorithm; checked in the tests against polynomials built
    from known roots): when every ``delta_j = T^j p(0)`` is nonzero,
    ``p`` has no zero on ``|w| = 1`` and the number of zeros inside is the
    number of negative products ``delta_1 ... delta_j``.  A box is certified
    when the sign of every ``delta_j`` is the same over the whole box; then
    every polynomial of the box has that count.  Each stage is scaled by
    ``1 / max(|p(0)|, |a_n|)`` (positive scalings keep every sign).

    Returns ``(count, ok)``, arrays ``(m,)``.
    """
    m = X0.shape[1]
    neg = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=np.int64)
    ok = np.ones(m, dtype=bool)
    u4 = 4.0 * _U
    with np.errstate(all="ignore"):  # failures end as nan/inf: not certified
        for n in range(nd, 0, -1):
            AX0, AX1 = np.abs(X0), np.abs(X1)
            P = AX0 + AX1
            ends = [0, n]
            s = np.maximum(AX0[0], AX0[n])
            ok &= s > 0
            f = 1.0 / s
            e0, e1 = X0[ends] * f, X1[ends] * f  # (2, m): p(0) and a_n
            E1, Ea = AX1[ends] * f, P[ends] * f
            er = R[ends] * f * (1.0 + u4) + _U * Ea
            (a0, c0), (a1, c1), (A1, C1) = e0, e1, E1
            (Aa, Ac), (ar, cr) = Ea, er
            x0, x1, xr, ax1, px = X0[:n], X1[:n], R[:n], AX1[:n], P[:n]
            y0, y1, yr, ay1, py = X0[n:0:-1], X1[n:0:-1], R[n:0:-1], AX1[n:0:-1], P[n:0:-1]
            n0 = a0 * x0 - c0 * y0
            n1 = (a0 * x1 + a1 * x0) - (c0 * y1 + c1 * y0)
            ga, gc = ar + u4 * Aa, cr + u4 * Ac
            nr = (A1 * ax1 + (Aa + ar) * xr + ga * px
                  + C1 * ay1 + (Ac + cr) * yr + gc * py) * (1.0 + 32.0 * _U)
            X0, X1, R = n0, n1, nr
            d = X0[0]
            ok &= np.abs(d) > np.abs(X1[0]) + R[0]
            neg ^= d < 0
            count += neg
    return count, ok


def _schur_cohn_point(X0, R, nd):
    """:func:`_schur_cohn_count` for single polynomials (no ``t`` term).

    ``X0`` (nd + 1, m) ascending coefficients, ``R`` their error radii
    (rounding); the same recursion and error bound without the affine
    part, about half the work.  Returns ``(count, ok)``.
    """
    m = X0.shape[1]
    neg = np.zeros(m, dtype=bool)
    count = np.zeros(m, dtype=np.int64)
    ok = np.ones(m, dtype=bool)
    u4 = 4.0 * _U
    with np.errstate(all="ignore"):
        for n in range(nd, 0, -1):
            AX = np.abs(X0)
            s = np.maximum(AX[0], AX[n])
            ok &= s > 0
            f = 1.0 / s
            a0, c0 = X0[0] * f, X0[n] * f
            Aa, Ac = AX[0] * f, AX[n] * f
            ar = R[0] * f * (1.0 + u4) + _U * Aa
            cr = R[n] * f * (1.0 + u4) + _U * Ac
            n0 = a0 * X0[:n] - c0 * X0[n:0:-1]
            nr = ((Aa + ar) * R[:n] + (ar + u4 * Aa) * AX[:n]
                  + (Ac + cr) * R[n:0:-1] + (cr + u4 * Ac) * AX[n:0:-1]) * (1.0 + 16.0 * _U)
            X0, R = n0, nr
            d = X0[0]
            ok &= np.abs(d) > R[0]
            neg ^= d < 0
            count += neg
    return count, ok


def _dominant_of_roots(roots):
    """Dominant root (``Im >= 0``), its multiplicity class and the next radius.

    Returns ``(z, k, rho1, rho2)``: ``k = 1`` for a real dominant root,
    2 for a complex pair (``|Im z| > 1e-10 |z|``); ``rho2`` the largest
    modulus of the other ``nd - k`` roots (0 if none).
    """
    m, nd = roots.shape
    mod = np.abs(roots)
    order = np.argsort(-mod, axis=1)
    ms = np.take_along_axis(mod, order, axis=1)
    z = roots[np.arange(m), order[:, 0]]
    z = np.where(z.imag < 0, z.conj(), z)
    real = np.abs(z.imag) <= 1e-10 * ms[:, 0]
    z = np.where(real, z.real + 0j, z)
    k = np.where(real, 1, 2)
    pad = np.concatenate([ms, np.zeros((m, 2))], axis=1)
    rho2 = np.where(real, pad[:, 1], pad[:, 2])
    return z, k, ms[:, 0], rho2


def _certify_intervals(bl, bh, dl, dh, fam):
    """Certificates of ``b``-intervals of a one-parameter family.

    Interval ``[bl, bh]`` (arrays), with the dominant data ``(z, k, rho1,
    rho2)`` of :func:`_dominant_of_roots` at both ends (``dl``, ``dh``).  A
    separating radius ``R`` between ``hi = max rho2`` and ``lo = min rho1``
    of the ends is certified (:func:`_schur_cohn_count` on ``p_b(R w)`` over
    the box of ``b`` in the interval widened by ``_BOX_SLACK``) when every
    polynomial of the family on the interval has exactly ``nd - k`` zeros
    in ``|z| < R`` and none on the circle.  The recursion has nonessential
    singularities (some ``delta_j = 0`` with no zero on the circle, e.g.
    ``delta_1 = a_0^2 - a_n^2 = 0`` when ``|p(0)| = R^n`` for a monic
    ``p``); they lie on curves in the ``(R, b)`` plane, so the radii
    ``hi + f (lo - hi)``, ``f`` in ``_SEP_FRACTIONS``, are all tried and the
    first that holds over the whole interval is kept.  Returns ``(good, k, R,
    lo_b, hi_b, rho2)``: ``[lo_b, hi_b]`` the ``b`` range a cell must lie in to
    use it, ``rho2`` the larger next radius of the ends.
    """
    kl, kh = dl[1], dh[1]
    lo1 = np.minimum(dl[2], dh[2])
    hi2 = np.maximum(dl[3], dh[3])
    sep = (kl == kh) & (lo1 > hi2 * (1.0 + 1e-9)) & (lo1 > 0)
    eta = _BOX_SLACK * np.maximum(np.abs(bl), np.abs(bh)) + 1e-300
    bm = 0.5 * (bl + bh)
    hw = (0.5 * (bh - bl) + eta) * (1.0 + 4.0 * _U) + _U * np.abs(bm)
    # every candidate radius in one batched recursion; the first that holds
    todo = np.flatnonzero(sep)
    fr = np.asarray(_SEP_FRACTIONS)
    Rc = hi2[todo, None] + fr[None, :] * (lo1 - hi2)[todo, None]  # (t, c)
    nc = fr.size
    ok = _box_count_ok(np.repeat(bm[todo], nc), np.repeat(hw[todo], nc), Rc.ravel(),
                       np.repeat(kl[todo], nc), fam).reshape(todo.size, nc)
    first = np.argmax(ok, axis=1)
    good = np.zeros(bl.size, dtype=bool)
    good[todo] = ok.any(axis=1)
    Rs = np.ones(bl.size)
    Rs[todo] = Rc[np.arange(todo.size), first]
    return good, kl, Rs, bl - 0.5 * eta, bh + 0.5 * eta, hi2


def _box_count_ok(bm, hw, R, k, fam):
    """True where ``p_b(R w)``, ``|b - bm| <= hw``, has ``nd - k`` zeros inside."""
    c0, r, exps, allow, nd = fam["c0"], fam["r"], fam["exps"], fam["allow"], fam["nd"]
    m = bm.size
    X0 = np.zeros((nd + 1, m))
    X1 = np.zeros((nd + 1, m))
    Rad = np.zeros((nd + 1, m))
    for j, e in enumerate(exps):
        e = int(e)
        pw = R ** e
        mid = c0[j] + bm * r[j]
        dev = hw * r[j]
        X0[e] = mid * pw
        X1[e] = dev * pw
        rad = (allow[j] + 4.0 * _U * (abs(c0[j]) + np.abs(bm * r[j]) + np.abs(dev))) * pw
        Rad[e] = (rad + (e + 4) * _U * (np.abs(X0[e]) + np.abs(X1[e]))) * (1.0 + 8.0 * _U)
    count, ok = _schur_cohn_count(X0, X1, Rad, nd)
    return ok & (count == nd - k)


def _family_roots(fam, b):
    """Companion roots of the family's core polynomial at parameters ``b``."""
    cvals = fam["c0"][None, :] + b[:, None] * fam["r"][None, :]
    return _companion_roots(cvals, fam["cols"], fam["nd"])


def _dominant_table(fam):
    """Warm-start table and interval certificates of a one-parameter family.

    Nodes are uniform in ``u = asinh(b / b_scale)`` over the family's range
    of ``b`` (``_TABLE_BASE`` base intervals); a base interval whose
    certificate fails anywhere is split into ``2**level`` sub-intervals (new
    nodes only), ``level`` in ``_TABLE_LEVELS``.  Exact companion eigenvalues at the nodes give
    the dominant root for the warm start; the certificates come from
    :func:`_certify_intervals`.
    """
    bs, blo, bhi = fam["b_scale"], fam["b_lo"], fam["b_hi"]
    u_lo, u_hi = math.asinh(blo / bs), math.asinh(bhi / bs)
    nb = _TABLE_BASE if u_hi > u_lo else 1
    h = (u_hi - u_lo) / nb if u_hi > u_lo else 1.0

    def nodes(un):
        bn = bs * np.sinh(un)
        bn[un <= u_lo] = blo
        bn[un >= u_hi] = bhi
        dom = _dominant_of_roots(_family_roots(fam, bn.ravel()))
        return bn, [a.reshape(bn.shape) for a in dom]

    un = u_lo + h * np.arange(nb + 1)
    bn, dom = nodes(un)
    # per base interval (rows): node values, (rows, 2**level + 1)
    nb_arr = np.stack([bn[:-1], bn[1:]], axis=1)
    nd_arr = [np.stack([a[:-1], a[1:]], axis=1) for a in dom]
    levels = np.zeros(nb, dtype=np.int64)
    rounds = []  # (rows, q, fields) of every refinement round
    todo = np.arange(nb)
    for step, level in enumerate(_TABLE_LEVELS):
        q = 2 ** level
        good, k, Rs, clo, chi, r2 = _certify_intervals(
            nb_arr[:, :-1].ravel(), nb_arr[:, 1:].ravel(),
            [a[:, :-1].ravel() for a in nd_arr], [a[:, 1:].ravel() for a in nd_arr], fam)
        zl, zh = nd_arr[0][:, :-1].ravel(), nd_arr[0][:, 1:].ravel()
        rounds.append((todo, q, (good, k, Rs, clo, chi, zl, zh - zl, r2)))
        bad = ~good.reshape(todo.size, q).all(axis=1)
        if step == len(_TABLE_LEVELS) - 1 or not bad.any():
            break
        todo = todo[bad]
        new_level = _TABLE_LEVELS[step + 1]
        levels[todo] = new_level
        # refine: the new nodes between the old ones of the refined rows
        Q, rr = 2 ** new_level, 2 ** (new_level - level)
        kk = np.arange(Q + 1)
        fresh = kk % rr != 0
        bnew, dnew = nodes(u_lo + h * (todo[:, None] + kk[fresh][None, :] / Q))
        old_b, old_d = nb_arr[bad], [a[bad] for a in nd_arr]
        nb_arr = np.empty((todo.size, Q + 1))
        nb_arr[:, ::rr], nb_arr[:, fresh] = old_b, bnew
        nd_new = []
        for a_old, a_new in zip(old_d, dnew):
            a = np.empty((todo.size, Q + 1), dtype=a_old.dtype)
            a[:, ::rr], a[:, fresh] = a_old, a_new
            nd_new.append(a)
        nd_arr = nd_new
    # flatten: base interval i owns sub-intervals off[i] .. off[i] + 2**levels[i]
    sizes = 2 ** levels
    off = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    total = int(sizes.sum())
    out = None
    for rows, q, fields in rounds:
        final = np.flatnonzero(sizes[rows] == q)
        if out is None:
            out = [np.empty(total, dtype=f.dtype) for f in fields]
        ar = np.arange(q)
        dest = (off[rows[final]][:, None] + ar).ravel()
        src = (final[:, None] * q + ar).ravel()
        for o, f in zip(out, fields):
            o[dest] = f[src]
    good, k, Rs, clo, chi, zl, dz, r2 = out
    return dict(u_lo=u_lo, h=h, nb=nb, levels=levels, scale=sizes.astype(float),
                off=off, good=good, k=k, R=Rs, lo=clo, hi=chi, zl=zl, dz=dz, rho2=r2,
                n_nodes=total + 1)


def _dominant_chunk(cs, b, fam, tab, tol=_RHO_TOL):
    r"""Certified spectral radius of a chunk of a one-parameter family.

    ``cs`` the coefficient columns of the chunk (floats where constant over
    the family), ``b`` (m,) the cells' parameter.  Each cell: warm start
    from the table (linear in ``u``), ``_DOM_NEWTON`` Newton steps on the
    dominant root only, then

    * the disc ``|w - z| <= e``, ``e = nd (|p| + gamma S) / (|p'| - gamma
      S')`` (``S``, ``S'`` the sums ``sum |c_j| |z|^{e_j}`` of ``p`` and
      ``p'``, ``gamma = 10 (nd + 1) eps`` the Horner rounding bound) holds a
      root (``p'/p = sum 1/(z - r_i)``); so does its mirror image;
    * the cell's interval certificate says that exactly ``k`` roots lie
      outside ``|z| = R``.  With the disc(s) outside the circle (and
      disjoint from the mirror disc when ``k = 2``), they hold exactly those
      ``k`` roots, so ``|rho - |z|| <= e``.

    Accepted when ``2 e <= tol max(1, rho)``.  Returns ``(rho, ok, z, e,
    j)`` (``j`` the table interval); the cells not accepted go to
    :func:`_dominant_rescue`.
    """
    m = b.size
    with np.errstate(all="ignore"):
        if tab["nb"] > 1:
            t = (np.arcsinh(b * (1.0 / fam["b_scale"])) - tab["u_lo"]) * (1.0 / tab["h"])
            i0 = np.clip(t.astype(np.int64), 0, tab["nb"] - 1)
            sc = tab["scale"].take(i0)
            t = (t - i0) * sc
            s = np.minimum(np.maximum(t, 0.0).astype(np.int64), sc.astype(np.int64) - 1)
            j = tab["off"].take(i0) + s
            w = t - s
        else:
            j = np.zeros(m, dtype=np.int64)
            w = np.zeros(m)
        z = tab["zl"].take(j) + w * tab["dz"].take(j)
        z, rho, e = _newton_dominant(z, cs, fam, _DOM_NEWTON)
        ok = _interval_ok(cs, b, z, rho, e, j, fam, tab, tol)
    return rho, ok, z, e, j


def _newton_dominant(z, cs, fam, steps):
    """``steps`` Newton steps from ``z``; returns ``(z, |z|, e)`` (the disc
    radius of :func:`_disc_bound` at the final ``z``)."""
    exps = fam["exps"]
    # complex copies of the varying columns: complex-complex arithmetic is
    # ~2x faster in numpy than mixed complex-real
    csc = [c if isinstance(c, float) else c.astype(complex) for c in cs]
    for _ in range(steps):
        p, dp = _sparse_horner(z, csc, exps)
        z = z - p / dp
    p, dp = _sparse_horner(z, csc, exps)
    rho, e = _disc_bound(z, p, dp, cs, fam)
    return z, rho, e


def _interval_ok(cs, b, z, rho, e, j, fam, tab, tol):
    """The conditions of :func:`_dominant_chunk` with interval ``j``."""
    k = np.where(np.abs(z.imag) > e, 2, 1)
    ok = ((2.0 * e <= tol * np.maximum(1.0, rho)) & tab["good"].take(j)
          & (k == tab["k"].take(j)) & (rho - e > tab["R"].take(j))
          & (b >= tab["lo"].take(j)) & (b <= tab["hi"].take(j)))
    for col in fam["check"]:  # affine fit of the other varying columns
        ok &= np.abs(cs[col] - (fam["c0"][col] + b * fam["r"][col])) <= fam["allow"][col]
    return ok


def _dominant_rescue(cs, b, z, e, j, fam, tab, tol=_RHO_TOL):
    """Second chance for the cells :func:`_dominant_chunk` did not accept.

    Batched over the whole group: the cells whose disc is still too wide
    take more Newton steps (``_NEWTON_MAX_ITER`` in all; slow near a double
    root) and the interval conditions again; every converged cell still not
    accepted gets a certificate of its own (:func:`_cell_certificates`).
    Returns ``(rho, ok)``.
    """
    with np.errstate(all="ignore"):
        rho = np.abs(z)
        ok = np.zeros(z.size, dtype=bool)
        slow = np.flatnonzero(~(2.0 * e <= tol * np.maximum(1.0, rho)))
        if slow.size:
            e = e.copy()
            csl = [c if isinstance(c, float) else c[slow] for c in cs]
            zs, rho[slow], e[slow] = _newton_dominant(z[slow], csl, fam,
                                                      _NEWTON_MAX_ITER - _DOM_NEWTON)
            z = z.copy()
            z[slow] = zs
            ok[slow] = _interval_ok(csl, b[slow], zs, rho[slow], e[slow], j[slow], fam,
                                    tab, tol)
        conv = 2.0 * e <= tol * np.maximum(1.0, rho)
        idx = np.flatnonzero(conv & ~ok)
        if idx.size:
            k = np.where(np.abs(z.imag) > e, 2, 1)
            ok[idx] = _cell_certificates([c if isinstance(c, float) else c[idx] for c in cs],
                                         rho[idx], e[idx], k[idx],
                                         tab["rho2"].take(j[idx]), fam)
    return rho, ok


def _cell_certificates(cs, rho, e, k, rho2, fam):
    """Per-cell certificate: exactly ``k`` roots outside ``|z| = R``.

    ``R`` between the next radius of the table (``rho2``) and the disc's
    inner edge ``rho - e``; :func:`_schur_cohn_point` on the cell's own
    polynomial, two radii tried.  True where it holds (see
    :func:`_dominant_chunk` for the conclusion).
    """
    nd, exps = fam["nd"], fam["exps"]
    ok = np.zeros(rho.size, dtype=bool)
    inner = rho - e
    for frac in (0.5, 0.25):
        todo = np.flatnonzero(~ok)
        if not todo.size:
            break
        R = rho2[todo] + frac * (inner[todo] - rho2[todo])
        X0 = np.zeros((nd + 1, todo.size))
        Rad = np.zeros((nd + 1, todo.size))
        for c, ex in zip(cs, exps):
            ex = int(ex)
            cv = c if isinstance(c, float) else c[todo]
            X0[ex] = cv * R ** ex
            Rad[ex] = (ex + 4) * _U * np.abs(X0[ex])
        count, okc = _schur_cohn_point(X0, Rad, nd)
        ok[todo] = okc & (count == nd - k[todo]) & (inner[todo] > R) & (R > 0)
    return ok


def _disc_bound(z, p, dp, cs, fam):
    """``|z|`` and the radius ``e`` of the Newton inclusion disc about ``z``."""
    nd = fam["nd"]
    az = np.abs(z)
    S, dS = _sparse_horner(az, [abs(c) for c in cs], fam["exps"])
    gamma = 10.0 * (nd + 1) * np.finfo(float).eps
    den = np.abs(dp) - gamma * dS
    # (1 + 16 u): the rounding of these few operations, so e is an upper bound
    e = nd * (np.abs(p) + gamma * S) / np.where(den > 0, den, np.nan) * (1.0 + 16.0 * _U)
    e[~np.isfinite(e)] = np.inf
    return az, e


def _one_parameter_family(stats, cols, nd, chunk):
    """Fit ``c(b) = c0 + b r`` to the group's core coefficients.

    ``b`` is the varying coefficient column of largest magnitude (for the
    closed forms: ``T a`` times a whole number); ``r`` and ``c0`` come from
    the cells where it is smallest and largest (``chunk(i)``: coefficients
    of chunk ``i``, see :func:`_pivot_stats`); the other varying columns
    must follow the fit to ``allow`` (64 ulp of the column's scale), which is
    checked cell by cell (``check``).  Returns the family as a dict.
    """
    cmin, cmax = stats["min"][cols], stats["max"][cols]
    var = np.flatnonzero(cmin != cmax)
    scale = np.maximum(np.abs(cmin), np.abs(cmax))
    t = cols.size
    if var.size == 0:
        piv = None
        c0 = cmin.copy()
        r = np.zeros(t)
        b_lo = b_hi = 0.0
        b_scale = 1.0
    else:
        piv = int(var[np.argmax(scale[var])])
        rlo, rhi, minpos = _pivot_stats(stats, int(cols[piv]), chunk)
        rlo, rhi = rlo[cols], rhi[cols]
        b_lo, b_hi = float(cmin[piv]), float(cmax[piv])
        r = (rhi - rlo) / (b_hi - b_lo)
        r[piv] = 1.0
        const = cmin == cmax
        r[const] = 0.0
        c0 = rlo - r * b_lo
        c0[piv] = 0.0
        c0[const] = cmin[const]
        b_scale = 0.5 * minpos
    allow = 64.0 * _U * scale
    allow[[j for j in range(t) if j == piv or cmin[j] == cmax[j]]] = 0.0
    check = [int(j) for j in var if j != piv]
    exps = nd - cols
    return dict(piv=piv, c0=c0, r=r, b_lo=b_lo, b_hi=b_hi, b_scale=b_scale,
                allow=allow, check=check, cols=cols, exps=exps, nd=nd)


def _columns(cvals, fam):
    """Coefficient columns of a chunk: floats where constant in the family."""
    out = []
    for j in range(cvals.shape[1]):
        if fam["r"][j] == 0.0 and fam["allow"][j] == 0.0 and j != fam["piv"]:
            out.append(float(fam["c0"][j]))
        else:
            out.append(np.ascontiguousarray(cvals[:, j]))
    return out


def _fits_family(cvals, fam, max_fraction=0.01):
    """True when at most ``max_fraction`` of the cells violate the fit."""
    if not fam["check"]:
        return True
    b = cvals[:, fam["piv"]]
    bad = np.zeros(b.size, dtype=bool)
    for j in fam["check"]:
        bad |= np.abs(cvals[:, j] - (fam["c0"][j] + b * fam["r"][j])) > fam["allow"][j]
    return bool(bad.mean() <= max_fraction)


def _column_stats(stats, co):
    """Update the group's per-column minima and maxima with a chunk."""
    cmin = np.array([co[:, j].min() for j in range(co.shape[1])])
    cmax = np.array([co[:, j].max() for j in range(co.shape[1])])
    if stats is None:
        return dict(min=cmin, max=cmax, chunk_min=[cmin], chunk_max=[cmax])
    stats["min"] = np.minimum(stats["min"], cmin)
    stats["max"] = np.maximum(stats["max"], cmax)
    stats["chunk_min"].append(cmin)
    stats["chunk_max"].append(cmax)
    return stats


def _pivot_stats(stats, col, chunk):
    """Rows at the smallest and largest value of column ``col`` and its
    smallest nonzero magnitude; ``chunk(i)`` returns the coefficients of
    chunk ``i``."""
    imin = int(np.argmin([c[col] for c in stats["chunk_min"]]))
    imax = int(np.argmax([c[col] for c in stats["chunk_max"]]))
    co = chunk(imin)
    row_min = co[np.argmin(co[:, col])].copy()
    co = chunk(imax)
    row_max = co[np.argmax(co[:, col])].copy()
    minpos = math.inf
    for i in range(len(stats["chunk_min"])):
        if stats["chunk_min"][i][col] <= 0 <= stats["chunk_max"][i][col]:
            a = np.abs(chunk(i)[:, col])  # one contiguous copy
            a[a == 0] = np.inf
            minpos = min(minpos, float(a.min()))
        else:
            minpos = min(minpos, float(np.abs(stats["chunk_min"][i][col])),
                         float(np.abs(stats["chunk_max"][i][col])))
    return row_min, row_max, minpos


def _radius_polynomial(task, user, timing, cont, shape, chunk_cells, progress):
    """Certified spectral radius on the closed-form characteristic polynomial.

    Pass 1 computes the coefficients chunk by chunk (kept for pass 2 when
    they fit in ``_CACHE_BYTES``): the group's sparsity pattern and column
    ranges.  A one-parameter family (``c(b) = c0 + b r``, checked) of core
    degree ``<= _DOM_MAX_DEGREE`` takes the dominant-root route
    (:func:`_dominant_table`, :func:`_dominant_chunk`); any other group
    the all-roots route (:func:`_radius_allroots`).  Cells that do not
    certify fall back to companion eigenvalues.

    Returns ``(rho, n_fallback, route)``, ``route`` one of ``"dominant"``,
    ``"all roots"``, ``"zero"``.
    """
    # scalars stay scalars (the closed forms then do less array work)
    flat = {k: (v if v.ndim == 0 else np.broadcast_to(v, shape).reshape(-1))
            for k, v in cont.items()}

    def compute(ix):
        return _coefficients(task, user, timing,
                             {k: (v if v.ndim == 0 else v[ix]) for k, v in flat.items()})

    return _radius_of_coefficients(compute, shape, chunk_cells, progress)


def _radius_of_coefficients(compute, shape, chunk_cells, progress=None):
    """Worker of :func:`_radius_polynomial` on any batch of polynomials.

    ``compute(ix)`` returns the monic coefficients (highest power first,
    shape ``(m, n + 1)``) of the cells ``ix`` (a slice or an integer array
    into the flattened ``shape``); it is called chunk by chunk.
    """
    size = int(np.prod(shape))
    slices = _slices(size, chunk_cells)
    stats, cache, first, nbytes = None, [], None, 0
    for sl in slices:
        co = compute(sl)
        stats = _column_stats(stats, co)
        if first is None:
            first = co
        nbytes += co.nbytes
        if cache is not None:
            cache.append(co)
            if nbytes > _CACHE_BYTES:
                cache = None
    nz = (stats["min"] != 0) | (stats["max"] != 0)
    nd = int(np.flatnonzero(nz).max())
    cols = np.flatnonzero(nz[: nd + 1])
    exps = nd - cols
    if nd == 0:
        if progress is not None:
            progress(size)
        return np.zeros(shape), 0, "zero"

    def chunk(i):
        if cache is not None:
            return cache[i]
        if i == 0:
            return first
        return compute(slices[i])

    def chunks():
        for i, sl in enumerate(slices):
            yield sl, chunk(i)

    fam = _one_parameter_family(stats, cols, nd, chunk) if nd <= _DOM_MAX_DEGREE else None
    # the fit is checked cell by cell anyway; here it picks the route (on the
    # cached chunks, or the first one)
    if fam is None or not all(_fits_family(c[:, cols], fam)
                              for c in (cache if cache is not None else [first])):
        rho, nfb = _radius_allroots(compute, shape, chunks(), nd, cols, exps,
                                    chunk_cells, progress)
        return rho, nfb, "all roots"
    tab = _dominant_table(fam)
    rho = np.empty(size)
    pending = []  # (positions, coefficient rows, z, j) of cells not yet accepted
    for sl, co in chunks():
        cvals = co[:, cols]
        for sub in _slices(cvals.shape[0], _DOM_CHUNK):
            cv = cvals[sub]
            cs = _columns(cv, fam)
            b = cs[fam["piv"]] if fam["piv"] is not None else np.zeros(cv.shape[0])
            r, ok, z, e, j = _dominant_chunk(cs, b, fam, tab)
            rho[sl.start + sub.start: sl.start + sub.stop] = r
            bad = np.flatnonzero(~ok)
            if bad.size:
                pending.append((sl.start + sub.start + bad, cv[bad], z[bad], e[bad],
                                j[bad]))
        if progress is not None:
            progress(sl.stop - sl.start)
    n_fallback = 0
    if pending:
        pos, cv_all, z_all, e_all, j_all = (np.concatenate(a) for a in zip(*pending))
        for sub in _slices(pos.size, _DOM_CHUNK):
            cv = cv_all[sub]
            cs = _columns(cv, fam)
            b = cs[fam["piv"]] if fam["piv"] is not None else np.zeros(cv.shape[0])
            r, ok = _dominant_rescue(cs, b, z_all[sub], e_all[sub], j_all[sub], fam, tab)
            bad = ~ok
            if bad.any():
                n_fallback += int(bad.sum())
                r[bad] = np.max(np.abs(_companion_roots(cv[bad], cols, nd)), axis=1)
            rho[pos[sub]] = r
    return rho.reshape(shape), n_fallback, "dominant"


def _radius_allroots(compute, shape, chunks, nd, cols, exps, chunk_cells, progress):
    """Certified Newton on all roots (:func:`_certified_radius`).

    Warm start: exact roots (companion eigenvalues) on a coarse sub-grid,
    every ``_COARSE_STRIDE``-th point along each axis of ``shape``; every
    point starts from its nearest coarse point.  Points that do not certify
    fall back to companion eigenvalues.  Returns ``(rho, n_fallback)``.
    """
    size = int(np.prod(shape))
    rho = np.empty(size)
    s = _COARSE_STRIDE
    cpos = [np.arange(0, L, s) for L in shape]
    cshape = tuple(c.size for c in cpos)
    if shape:
        cflat = np.ravel_multi_index(np.meshgrid(*cpos, indexing="ij"), shape).reshape(-1)
    else:
        cflat = np.zeros(1, dtype=np.int64)
    ncoarse = int(np.prod(cshape))
    croots = np.empty((ncoarse, nd), dtype=complex)
    csep = np.empty(ncoarse)
    cchunk = max(1, min(chunk_cells, _CHUNK_BYTES // (8 * 3 * nd * nd)))
    for sl in _slices(ncoarse, cchunk):
        co = compute(cflat[sl])
        croots[sl] = _companion_roots(co[:, cols], cols, nd)
        csep[sl] = _min_separation(croots[sl])
    chunk = max(1, min(chunk_cells, _ROOT_BYTES // (16 * nd)))
    n_fallback = 0
    for osl, co_all in chunks:
        for isl in _slices(osl.stop - osl.start, chunk):
            sl = slice(osl.start + isl.start, osl.start + isl.stop)
            cvals = co_all[isl][:, cols]
            m = sl.stop - sl.start
            if shape:
                idx = np.unravel_index(np.arange(sl.start, sl.stop), shape)
                cidx = tuple(np.minimum((i + s // 2) // s, c - 1)
                             for i, c in zip(idx, cshape))
                ci = np.ravel_multi_index(cidx, cshape)
            else:
                ci = np.zeros(m, dtype=int)
            r, ok = _certified_radius(cvals, exps, nd, croots[ci], csep[ci])
            bad = ~ok
            if np.any(bad):
                n_fallback += int(bad.sum())
                r[bad] = np.max(np.abs(_companion_roots(cvals[bad], cols, nd)), axis=1)
            rho[sl] = r
        if progress is not None:
            progress(osl.stop - osl.start)
    return rho.reshape(shape), n_fallback


def _radius_eigvals(task, user, timing, cont, shape, n, chunk_cells, progress):
    """Spectral radius by batched eigenvalues of the stacked ``A``."""
    size = int(np.prod(shape))
    flat = {k: np.broadcast_to(v, shape).reshape(-1) for k, v in cont.items()}
    rho = np.empty(size)
    for sl in _slices(size, _chunk_for(n, chunk_cells)):
        pa = _plant_arrays(task, user, **timing, **{k: v[sl] for k, v in flat.items()})
        rho[sl] = _radius_of_stack(np.asarray(pa.A).reshape(-1, n, n))
        if progress is not None:
            progress(sl.stop - sl.start)
    return rho.reshape(shape)


_METHODS = ("auto", "eigvals", "polynomial")


def _spectral_radius(task, user, *, method="auto", chunk_cells=65536, progress=None,
                     **params):
    """Worker of :func:`loop_spectral_radius`; also returns the method note."""
    if method not in _METHODS:
        raise ValueError(f"method={method!r} is not one of {_METHODS}")
    p = _resolve(task, user, params)
    chunk_cells = _check_count(chunk_cells, "chunk_cells")
    # scalars of one plant structure: the timing, and the operator's arm
    scal = _TIMING + ARM_KEYWORDS
    cont = {k: np.asarray(v, dtype=float) for k, v in p.items() if k not in scal}
    timing = {k: p[k] for k in scal if k in p}
    try:
        shape = np.broadcast_shapes(*(v.shape for v in cont.values()))
    except ValueError:
        shapes = ", ".join(f"{k} {v.shape}" for k, v in cont.items())
        raise ValueError(f"parameter arrays do not broadcast: {shapes}") from None
    probe = _plant_arrays(task, user, **timing, **{k: v.ravel()[:1] if v.ndim else v
                                                   for k, v in cont.items()})
    n = probe.A.shape[-1]
    step = float(probe.dt)
    if int(np.prod(shape)) == 0:
        return np.zeros(shape), step, "empty", 0
    use_poly = method == "polynomial" or (
        method == "auto" and n >= _POLY_MIN_STATES
        and _has_closed_form(task, user, timing, cont))
    if use_poly:
        rho, nfb, route = _radius_polynomial(task, user, timing, cont, shape,
                                             chunk_cells, progress)
        how = {"dominant": "certified dominant root (Newton + Schur-Cohn interval "
                           "certificates)",
               "all roots": "certified Newton on all roots",
               "zero": "all roots at z = 0"}[route]
        note = (f"{how} of the closed-form characteristic polynomial "
                f"(tolerance {_RHO_TOL:g} max(1, rho)); {nfb} points fell back to "
                f"companion eigenvalues")
        return rho, step, note, nfb
    rho = _radius_eigvals(task, user, timing, cont, shape, n, chunk_cells, progress)
    return rho, step, "batched numpy.linalg.eigvals of the stacked closed-loop A", 0


def loop_spectral_radius(task, user, *, method="auto", chunk_cells=65536,
                         progress=None, **params):
    """Spectral radius of the closed loop, batched over parameter arrays.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    method : {"auto", "eigvals", "polynomial"}
        ``"eigvals"``: :func:`numpy.linalg.eigvals` of the stacked
        closed-loop matrices of :func:`symbolic.plant_arrays`, point by
        point.  ``"polynomial"``: the exact characteristic polynomial
        (:func:`symbolic.characteristic_coefficients`, closed form) and a
        *certified* spectral radius (see Notes and the module docstring);
        points that do not certify fall back to eigenvalues of the companion
        matrix.  ``"auto"`` (default): ``"polynomial"`` where the closed form
        exists (sensor at the servo rate, or the perfect user), else
        ``"eigvals"``.
    chunk_cells : int, optional
        Largest number of points per batched evaluation (further capped so
        the stacked arrays stay under ~64 MB).
    progress : callable, optional
        Called with the number of points finished after each chunk.
    **params
        Keywords of :func:`symbolic.closed_loop`; missing ones from
        :func:`models.params.paper_design`.  The continuous ones (``c``,
        ``c_tau``, ``k_d``, ``force``, ``human_gain``, ``error_scale``) may be
        arrays that broadcast together; the timing ones are scalars.

    Returns
    -------
    rho : ndarray
        Spectral radius per model step, shape of the broadcast parameters.
    step : float
        Model step (s): the sensor period (the servo period when ``N = 1``).

    Raises
    ------
    ValueError
        For bad values (as :func:`symbolic.plant_arrays`) or arrays that do
        not broadcast.
    TypeError
        For an unknown keyword.

    Notes
    -----
    Certification (``"polynomial"``): for any ``z`` the disc
    ``|w - z| <= n |p(z)/p'(z)|`` holds a root of the degree-``n``
    polynomial ``p`` (``p'/p = sum_i 1/(z - r_i)``), with the rounding
    error of the evaluation added.  Dominant-root route: the disc about the
    polished dominant root (and its mirror image, disjoint from it for a
    complex pair) lies outside a circle ``|z| = R`` outside which exactly
    ``k`` roots lie (``k`` = 1 or 2, a Schur-Cohn count certified with
    rounding bounds; Marden, Geometry of Polynomials), so those
    discs hold the ``k`` outermost roots.  All-roots route: ``n`` pairwise
    disjoint discs hold every root.  Either way the spectral radius is known
    to within the disc radius; a point is accepted when twice that is below
    ``1e-9 max(1, rho)``.  The result agrees with eigenvalues to about that
    tolerance, not bit for bit (and is more accurate than eigenvalues near
    a double root), and depends (within the tolerance) on the rest of the
    batch through the warm start (the table or the coarse grid), not on the
    chunking; ``method="eigvals"`` gives point-by-point results independent
    of the batch.  ``stable = rho < 1`` is certain wherever ``|rho - 1|``
    exceeds the tolerance.

    Examples
    --------
    No delays, ``N = 1``: ``rho = |1 - T a|`` (``T a = 0.4173994 g`` here).

    >>> rho, step = loop_spectral_radius("path", "perfect",
    ...                                  k_d=[0.5, 0.9], servo_delay=0.0,
    ...                                  sensor_period=1/300, sensor_latency=0.0)
    >>> [round(float(r), 6) for r in rho], round(step, 6)
    ([0.582601, 2.756594], 0.003333)
    """
    rho, step, _, _ = _spectral_radius(task, user, method=method,
                                       chunk_cells=chunk_cells, progress=progress,
                                       **params)
    return rho, step


def _check_count(value, name, minimum=1):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}={value!r} must be an integer >= {minimum}")
    if value < minimum:
        raise ValueError(f"{name}={value!r} is outside [{minimum}, inf)")
    return int(value)


# ------------------------------------------------------------------- axes
def _parse_axis(spec, argname):
    """Validate ``(name, lo, hi, n)``; return the tuple with floats/int."""
    try:
        name, lo, hi, n = spec
    except (TypeError, ValueError):
        raise ValueError(f"{argname}={spec!r} must be a tuple (name, lo, hi, n)") from None
    if name not in AXES:
        raise ValueError(f"{argname}: name={name!r} is not one of {', '.join(AXES)}")
    vals = []
    for label, v in (("lo", lo), ("hi", hi)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real) \
                or not math.isfinite(float(v)):
            raise ValueError(f"{argname}: {label}={v!r} must be a finite number")
        vals.append(float(v))
    lo, hi = vals
    d_lo, lo_closed, d_hi, hi_closed = _DOMAIN[name]
    rng = f"{'[' if lo_closed else '('}{d_lo:g}, {d_hi:g}{']' if hi_closed else ')'}"
    for label, v in (("lo", lo), ("hi", hi)):
        ok = (v >= d_lo if lo_closed else v > d_lo) and (v <= d_hi if hi_closed else v < d_hi)
        if not ok:
            raise ValueError(f"{argname}: {label}={v:g} is outside {rng} for {name}")
    if not lo < hi:
        raise ValueError(f"{argname}: lo={lo:g} must be below hi={hi:g}")
    n = _check_count(n, f"{argname}: n", minimum=2)
    return name, lo, hi, n


def _whole_ticks(name, lo, hi, n, unit):
    """Whole multiples of ``unit`` in [lo, hi], at most n evenly in ticks."""
    k_lo = math.ceil(lo / unit - 1e-9)
    k_hi = math.floor(hi / unit + 1e-9)
    if k_hi < k_lo:
        raise ValueError(
            f"{name} range [{lo:g}, {hi:g}] s holds no whole multiple of {unit:g} s"
        )
    ticks = np.unique(np.rint(np.linspace(k_lo, k_hi, n)).astype(int))
    return ticks


def _axis_values(name, lo, hi, n, params):
    """Grid values of an axis and, for timing axes, the integer counts."""
    if name == "servo_delay" or name == "human_delay":
        ticks = _whole_ticks(name, lo, hi, n, params["servo_period"])
        return ticks * params["servo_period"]
    if name == "sensor_latency":
        ticks = _whole_ticks(name, lo, hi, n, params["sensor_period"])
        return ticks * params["sensor_period"]
    return np.linspace(lo, hi, n)


def _timing_counts(params):
    from symbolic.timing import structure_of

    return structure_of(servo_period=params["servo_period"],
                        servo_delay=params["servo_delay"],
                        sensor_period=params["sensor_period"],
                        sensor_latency=params["sensor_latency"],
                        human_delay=params["human_delay"])


def _timing_at_period(T, st):
    """Timing keywords at servo period ``T`` with the tick counts of ``st``."""
    N = st.sensor_ticks
    return dict(servo_period=T, servo_delay=st.servo_delay_ticks * T,
                sensor_period=N * T, sensor_latency=st.latency_frames * N * T,
                human_delay=st.human_delay_ticks * T)


# ----------------------------------------------------------------- result
def _readonly(a):
    a = np.array(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class GainMap:
    """A computed gain map (see :func:`gain_map`).

    Arrays are indexed ``[i_y, i_x]`` (rows along ``y``), as
    :func:`matplotlib.pyplot.pcolormesh` expects.

    Attributes
    ----------
    task, user : str
    x_name, y_name : str
        Axis keywords.
    x, y : ndarray
        Axis values actually evaluated (timing axes snapped to whole ticks).
    x_unit, y_unit : str
        SI units of the axes.
    stable : ndarray of bool, (ny, nx)
        Spectral radius < 1.
    spectral_radius : ndarray, (ny, nx)
        Per model step.
    convergence_time_s : ndarray, (ny, nx)
        Time for the error to fall by 100 (s); inf where unstable.
    step_s : ndarray, (ny, nx)
        Model step of each cell (s): the sensor period.
    boundary : tuple of (float, tuple of (float, float))
        For each ``x`` value, the exact stable pieces ``(lo, hi)`` of the
        ``y`` parameter over its whole domain (not only the map's range);
        empty when not computed.
    boundary_method : str
        Method and tolerance of the boundary (from :mod:`analysis.stability`).
    fixed : Mapping
        Every other keyword, as evaluated.
    paper_point : tuple of float
        The paper's design values ``(x, y)`` of the two axis parameters
        (:func:`models.params.paper_design`).
    method : str
        How the cells were evaluated.
    """

    task: str
    user: str
    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    x_unit: str
    y_unit: str
    stable: np.ndarray
    spectral_radius: np.ndarray
    convergence_time_s: np.ndarray
    step_s: np.ndarray
    boundary: tuple
    boundary_method: str
    fixed: MappingProxyType
    paper_point: tuple
    method: str

    @property
    def shape(self):
        """``(ny, nx)``."""
        return self.stable.shape

    def boundary_dict(self):
        """JSON-ready boundary: x_name, y_name, units, method, boundary list.

        ``boundary`` is a list of ``{"x": value, "pieces": [[lo, hi], ...]}``
        (``hi`` may be ``Infinity`` for an unbounded parameter such as the
        force, written as the JSON extension ``Infinity`` by :mod:`json`; use
        :func:`save_gain_map`, which writes ``null`` instead).
        """
        return {
            "task": self.task, "user": self.user,
            "x_name": self.x_name, "y_name": self.y_name,
            "x_unit": self.x_unit, "y_unit": self.y_unit,
            "boundary": [{"x": float(xv), "pieces": [[float(a), float(b)] for a, b in pcs]}
                         for xv, pcs in self.boundary],
            "boundary_method": self.boundary_method,
            "fixed": {k: (v if isinstance(v, str) else float(v))
                      for k, v in self.fixed.items()},
            "paper_point": [float(v) for v in self.paper_point],
        }

    def csv_text(self):
        """CSV of every cell: x, y, stable, spectral radius, convergence time."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([f"{self.x_name} [{self.x_unit}]", f"{self.y_name} [{self.y_unit}]",
                    "stable", "spectral_radius", "convergence_time_s"])
        X, Y = np.meshgrid(self.x, self.y)
        for xv, yv, s, r, t in zip(X.ravel(), Y.ravel(), self.stable.ravel(),
                                   self.spectral_radius.ravel(),
                                   self.convergence_time_s.ravel()):
            w.writerow([repr(float(xv)), repr(float(yv)), int(s), repr(float(r)),
                        "inf" if math.isinf(t) else repr(float(t))])
        return buf.getvalue()


def _kd_to_g(k):
    return math.inf if k >= 1.0 else k / (1.0 - k)


def _g_to_kd(g):
    return 1.0 if math.isinf(g) else g / (1.0 + g)


def _through_loop_gain(task, user, params):
    """True when force and k_d enter the plant only through ``a``.

    The canonical model has ``a = c (1 - c_tau) F s k_d / (1 - k_d)``; this
    is *checked* on the plant: the closed-loop matrices at ``(F, g)`` and
    ``(2F, g/2)`` must agree to 1e-10 (relative).
    """
    p = {k: v for k, v in params.items() if k not in ("force", "k_d")}
    F = float(params["force"])
    g = 1.0
    A1 = _plant_arrays(task, user, force=F, k_d=_g_to_kd(g), **p).A
    A2 = _plant_arrays(task, user, force=2.0 * F, k_d=_g_to_kd(g / 2.0), **p).A
    return bool(np.allclose(A1, A2, rtol=1e-10, atol=1e-12 * np.abs(A1).max()))


def _scaled_pieces(pieces, factor, kind):
    """Map stable pieces of the reference to another column.

    ``kind="k_d"``: pieces in k_d at force F0 -> at force F, ``g' = g F0/F``
    (``factor = F0/F``).  ``kind="force"``: pieces in force at ``k_d = k0``
    -> at ``k_d = k``, ``F' = F g(k0)/g(k)`` (``factor = g(k0)/g(k)``).
    Both maps are increasing, so pieces stay pieces.
    """
    out = []
    for lo, hi in pieces:
        if kind == "k_d":
            lo2 = _g_to_kd(_kd_to_g(lo) * factor)
            hi2 = _g_to_kd(_kd_to_g(hi) * factor)
        else:
            lo2, hi2 = lo * factor, hi * factor
        out.append((float(lo2), float(hi2)))
    return tuple(out)


def _boundary_fast(task, user, x_name, y_name, xs, params):
    """Boundary of a force / k_d map from one exact stable set.

    The loop depends on force and k_d only through ``a`` (checked), so the
    stable k_d set at any force follows from the set at the nominal force
    by ``g -> g F0 / F`` (and the force set at any k_d from the one at a
    nominal k_d by ``F -> F g(k0)/g(k)``): exact maps of exact sets.
    """
    from analysis import stability

    base = {k: v for k, v in params.items() if k not in ("force", "k_d")}
    if y_name == "k_d":
        F0 = float(params["force"])
        ref = stability.stable_kd_intervals(task, user, force=F0, **base)
        cols = [(float(xv), _scaled_pieces(ref.intervals, F0 / float(xv), "k_d"))
                for xv in xs]
        how = f"stable k_d set at force {F0:g}"
    else:
        k0 = float(params["k_d"]) if 0.0 < float(params["k_d"]) < 1.0 else 0.5
        ref = stability.stable_intervals("force", task, user, k_d=k0, **base)
        g0 = _kd_to_g(k0)
        rho0, _ = loop_spectral_radius(task, user, method="eigvals", k_d=0.0,
                                       force=float(params["force"]), **base)
        at_zero = ((0.0, math.inf),) if float(rho0) < 1.0 else ()
        cols = [(float(xv), at_zero if xv == 0.0 else
                 _scaled_pieces(ref.intervals, g0 / _kd_to_g(float(xv)), "force"))
                for xv in xs]
        how = f"stable force set at k_d {k0:g}"
    method = (f"{ref.method} (tolerance {ref.tolerance:g}) of the {how} "
              f"(analysis.stability), mapped exactly to every column: the plant "
              f"depends on force and k_d only through a = c (1 - c_tau) F s "
              f"k_d/(1 - k_d) (checked)")
    return tuple(cols), method


def _boundary(task, user, x_name, y_name, xs, ys, params):
    """Exact stable pieces in ``y`` at every ``x``; (tuple, method str)."""
    from analysis import stability

    if y_name == "servo_period":
        return (), ("not available: analysis.stability does not scan servo_period "
                    "(delays held in whole ticks)")
    if {x_name, y_name} == {"force", "k_d"} and _through_loop_gain(task, user, params):
        return _boundary_fast(task, user, x_name, y_name, xs, params)
    st0 = _timing_counts(params)
    out, method = [], ""
    for xv in xs:
        p = dict(params)
        p.pop(y_name, None)
        if x_name == "servo_period":
            p.update(_timing_at_period(float(xv), st0))
        else:
            p[x_name] = float(xv)
        if y_name == "k_d":
            res = stability.stable_kd_intervals(task, user, **p)
        elif y_name in ("servo_delay", "sensor_latency", "human_delay"):
            res = stability.stable_intervals(y_name, task, user,
                                             bounds=(float(ys[0]), float(ys[-1])), **p)
        else:
            res = stability.stable_intervals(y_name, task, user, **p)
        out.append((float(xv), tuple((float(a), float(b)) for a, b in res.intervals)))
        method = f"{res.method} (tolerance {res.tolerance:g}), analysis.stability"
    if y_name in ("servo_delay", "sensor_latency", "human_delay"):
        method += "; pieces are closed runs [first, last] of stable whole-step values"
    return tuple(out), method


def _make_progress(progress, total, desc):
    if progress is None or progress is False:
        return None, None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc=desc, unit="cell", unit_scale=True, delay=1.5,
                   leave=False)
        return bar.update, bar
    if callable(progress):
        return progress, None
    raise ValueError(f"progress={progress!r} must be None, a bool or a callable")


def gain_map(task, user, *, x, y, method="auto", chunk_cells=65536, progress=None,
             boundary=True, **fixed):
    """Stability, spectral radius and convergence time on a 2-D grid.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    x, y : tuple (name, lo, hi, n)
        Axis keyword (one of :data:`AXES`), range in SI units and number of
        values (>= 2).  Timing axes are snapped to whole ticks (see the
        module docstring).
    method : {"auto", "eigvals", "polynomial"}
        Spectral-radius method, see :func:`loop_spectral_radius`.
    chunk_cells : int, optional
        Cells per batched evaluation (capped by memory, ~64 MB).
    progress : bool or callable, optional
        ``True``: a tqdm bar on stderr, shown once the map has taken 1.5 s;
        a callable receives the number of cells finished after each chunk.
    boundary : bool, optional
        Compute the exact stable pieces in ``y`` at each ``x`` (default).
    **fixed
        Any other keyword of :func:`symbolic.closed_loop` (SI units);
        default :func:`models.params.paper_design`.

    Returns
    -------
    GainMap

    Raises
    ------
    ValueError
        For a bad axis (unknown name, range outside the parameter's domain,
        ``n < 2``), equal axis names, or a bad fixed value.
    TypeError
        For an unknown keyword or a fixed keyword that is also an axis.
    """
    x = _parse_axis(x, "x")
    y = _parse_axis(y, "y")
    if x[0] == y[0]:
        raise ValueError(f"x and y are both {x[0]!r}; choose two different parameters")
    for name in (x[0], y[0]):
        if name in fixed:
            raise TypeError(f"{name!r} is a map axis and cannot also be a fixed keyword")
    chunk_cells = _check_count(chunk_cells, "chunk_cells")
    params = _resolve(task, user, fixed)
    names = (x[0], y[0])
    if "servo_period" in names and ({"servo_delay", "human_delay", "sensor_latency"}
                                    & set(names)):
        raise ValueError(
            "servo_period cannot be combined with a delay axis: with servo_period as "
            "an axis the delays are held in whole ticks"
        )
    st0 = _timing_counts(params)  # validates the fixed timing
    xs = _axis_values(*x, params)
    ys = _axis_values(*y, params)
    nx, ny = xs.size, ys.size
    paper = paper_design(task, user)
    paper_point = (float(paper[x[0]]), float(paper[y[0]]))

    rho = np.empty((ny, nx))
    step = np.empty((ny, nx))
    notes, n_fallback = set(), 0
    update, bar = _make_progress(progress, nx * ny, f"{task}/{user} map")
    try:
        timing_axes = [i for i, nm in enumerate(names) if nm in _TIMING]
        # groups: one per value of each timing axis (cells batched inside)
        if not timing_axes:
            groups = [(slice(None), slice(None), {})]
        elif timing_axes == [0]:
            groups = [(slice(None), slice(j, j + 1), {x[0]: xs[j]}) for j in range(nx)]
        elif timing_axes == [1]:
            groups = [(slice(i, i + 1), slice(None), {y[0]: ys[i]}) for i in range(ny)]
        else:
            groups = [(slice(i, i + 1), slice(j, j + 1), {x[0]: xs[j], y[0]: ys[i]})
                      for i in range(ny) for j in range(nx)]
        for rows, cols, tvals in groups:
            p = dict(params)
            for name, val in tvals.items():
                if name == "servo_period":
                    p.update(_timing_at_period(float(val), st0))
                else:
                    p[name] = float(val)
            gx = xs[cols][None, :]
            gy = ys[rows][:, None]
            if x[0] not in tvals:
                p[x[0]] = gx
            if y[0] not in tvals:
                p[y[0]] = gy
            r, dt, note, nfb = _spectral_radius(task, user, method=method,
                                                chunk_cells=chunk_cells,
                                                progress=update, **p)
            notes.add(note.split(";")[0])
            n_fallback += nfb
            rho[rows, cols] = np.broadcast_to(r, rho[rows, cols].shape)
            step[rows, cols] = dt
    finally:
        if bar is not None:
            bar.close()
    if boundary:
        bnd, bmethod = _boundary(task, user, x[0], y[0], xs, ys, params)
    else:
        bnd, bmethod = (), "not computed"
    fixed_out = {k: v for k, v in params.items() if k not in names}
    method_note = (
        "spectral radius: " + " + ".join(sorted(notes))
        + f" ({n_fallback} of {nx * ny} cells fell back to eigenvalues; chunks of <= "
        f"{chunk_cells} cells); stable iff rho < 1; t100 = step ln(100) / -ln(rho)"
    )
    if "servo_period" in names:
        method_note += "; servo_period axis: delays held at " + ", ".join(
            f"{k}={v}" for k, v in st0.as_dict().items())
    return GainMap(
        task=task, user=user, x_name=x[0], y_name=y[0],
        x=_readonly(xs), y=_readonly(ys),
        x_unit=parameter_unit(x[0], task), y_unit=parameter_unit(y[0], task),
        stable=_readonly(rho < 1.0), spectral_radius=_readonly(rho),
        convergence_time_s=_readonly(convergence_time(rho, step)),
        step_s=_readonly(step), boundary=bnd, boundary_method=bmethod,
        fixed=MappingProxyType(fixed_out), paper_point=paper_point, method=method_note,
    )


# --------------------------------------------------------------- plotting
_LABELS = {
    "k_d": r"$k_d$", "force": "force $F$", "c_tau": r"$c_\tau$",
    "servo_period": "servo period $T$", "servo_delay": "servo delay",
    "sensor_latency": "sensor latency", "human_gain": "human gain $K_h$",
    "human_delay": "human delay",
}


def plot_gain_map(result, ax=None, quantity="convergence_time_s"):
    """Draw a gain map: colour mesh, colour bar, boundary and paper point.

    Parameters
    ----------
    result : GainMap
    ax : matplotlib.axes.Axes, optional
        Default: a new figure.
    quantity : {"convergence_time_s", "spectral_radius"}
        Colour of the stable cells (log scale for the convergence time);
        unstable cells are grey.

    Returns
    -------
    dict
        ``mesh``, ``colorbar``, ``boundary`` (list of Line2D), ``paper``
        (Line2D or None) and ``ax``.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    if quantity not in ("convergence_time_s", "spectral_radius"):
        raise ValueError(
            f"quantity={quantity!r} is not one of 'convergence_time_s', 'spectral_radius'"
        )
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.8))
    vals = np.array(getattr(result, quantity), dtype=float)
    unstable = ~result.stable
    if quantity == "convergence_time_s":
        vals = np.ma.masked_where(unstable | (vals <= 0), vals)
        finite = vals.compressed()
        norm = LogNorm(vmin=finite.min(), vmax=finite.max()) if finite.size and \
            finite.min() < finite.max() else None
        label = "convergence time $t_{100}$ (s)"
    else:
        vals = np.ma.masked_where(unstable, vals)
        norm = None
        label = r"spectral radius $\rho$ (per step)"
    ax.set_facecolor("0.8")
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
    mesh = ax.pcolormesh(result.x, result.y, vals, shading="nearest", cmap=cmap, norm=norm)
    cbar = ax.figure.colorbar(mesh, ax=ax, label=label)
    lines = []
    if result.boundary:
        ylo, yhi = float(result.y[0]), float(result.y[-1])
        # ends of the scanned range are not stability boundaries
        if result.y_name in ("servo_delay", "sensor_latency", "human_delay"):
            edges = (ylo, yhi)
        else:
            edges = _DOMAIN.get(result.y_name, (None, None, None, None))[::2]
        npieces = max((len(p) for _, p in result.boundary), default=0)
        xs = np.array([b[0] for b in result.boundary])
        for k in range(npieces):
            for end in (0, 1):
                yv = np.array([p[k][end] if len(p) > k else np.nan
                               for _, p in result.boundary])
                keep = (yv >= ylo) & (yv <= yhi) & ~np.isin(yv, edges)
                yv = np.where(keep, yv, np.nan)
                if np.all(np.isnan(yv)):
                    continue
                (ln,) = ax.plot(xs, yv, color="crimson", lw=1.5,
                                label="exact stability boundary" if not lines else None)
                lines.append(ln)
    px, py = result.paper_point
    paper = None
    if result.x[0] <= px <= result.x[-1] and result.y[0] <= py <= result.y[-1]:
        (paper,) = ax.plot([px], [py], marker="*", ms=14, color="white", mec="black",
                           ls="none", label="paper design")
    ax.set_xlabel(f"{_LABELS[result.x_name]} ({result.x_unit})")
    ax.set_ylabel(f"{_LABELS[result.y_name]} ({result.y_unit})")
    ax.set_title(f"{result.task} task, {result.user} user")
    if lines or paper is not None:
        ax.legend(loc="best", fontsize="small", framealpha=0.7)
    return dict(ax=ax, mesh=mesh, colorbar=cbar, boundary=lines, paper=paper)


# ----------------------------------------------------------------- writing
def _umask():
    """The process umask, read without changing it where possible."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _atomic_write(path, write):
    """Call ``write(fileobj)`` on a temporary file, then rename to ``path``.

    The temporary file lives in the target's directory (same file system,
    so :func:`os.replace` is atomic) and gets the permissions a plain
    ``open(path, "w")`` would give.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.basename(path),
                               dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _json_safe(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def save_gain_map(result, directory, stem=None, *, dpi=120):
    """Write ``<stem>.png``, ``<stem>.csv`` and ``<stem>_boundary.json``.

    Each file is written to a temporary file in ``directory`` and renamed
    into place (:func:`os.replace`), so a reader never sees a partial file.
    Infinite piece ends are written as JSON ``null``.

    Parameters
    ----------
    result : GainMap
    directory : str or os.PathLike
        Created if missing.
    stem : str, optional
        Default ``gain_map_<task>_<user>``.
    dpi : int, optional

    Returns
    -------
    dict
        Paths written, keys ``png``, ``csv``, ``json``.
    """
    import matplotlib.pyplot as plt

    directory = os.fspath(directory)
    os.makedirs(directory, exist_ok=True)
    stem = stem or f"gain_map_{result.task}_{result.user}"
    paths = {
        "png": os.path.join(directory, f"{stem}.png"),
        "csv": os.path.join(directory, f"{stem}.csv"),
        "json": os.path.join(directory, f"{stem}_boundary.json"),
    }
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    try:
        plot_gain_map(result, ax=ax)
        fig.tight_layout()
        _atomic_write(paths["png"], lambda fh: fig.savefig(fh, format="png", dpi=dpi))
    finally:
        plt.close(fig)
    _atomic_write(paths["csv"], lambda fh: fh.write(result.csv_text().encode()))
    text = json.dumps(_json_safe(result.boundary_dict()), indent=1, allow_nan=False)
    _atomic_write(paths["json"], lambda fh: fh.write((text + "\n").encode()))
    return paths


def make_gain_map_files(task, user, *, x, y, out, method="auto", progress=None,
                        **fixed):
    """Compute one map and write its files: the unit of work of a process.

    :func:`gain_map` then :func:`save_gain_map`; what comes back is small
    and picklable, so that several maps can run on a
    :class:`concurrent.futures.ProcessPoolExecutor` (``scripts/gain_map.py``
    with ``--workers``).

    Returns
    -------
    summary : dict
        ``shape`` (ny, nx), ``stable_fraction``, ``boundary``
        (:meth:`GainMap.boundary_dict`).
    paths : dict
        The files written (see :func:`save_gain_map`).
    seconds : float
        Wall time of the computation and the writing (s).
    """
    t0 = time.perf_counter()
    m = gain_map(task, user, x=x, y=y, method=method, progress=progress, **fixed)
    paths = save_gain_map(m, out)
    summary = dict(shape=m.shape, stable_fraction=float(m.stable.mean()),
                   boundary=m.boundary_dict())
    return summary, paths, time.perf_counter() - t0
