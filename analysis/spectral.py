r"""Spectral radius of the closed loop, batched over parameter arrays.

:func:`loop_spectral_radius` evaluates the linearised closed loop of
:func:`symbolic.closed_loop` at many parameter points at once.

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
      for its dominant root only; Newton steps (sparse complex Horner); the
      Newton inclusion disc bounds that root; a root count outside a circle
      between it and the next root, certified over a whole ``b``-interval of
      the table (or, failing that, for the cell alone), proves that no
      other root lies there: a Schur-Cohn (Marden) count in affine
      arithmetic with rounding bounds up to core degree 16, above it (the
      47-state human delay lines) the argument principle on the circle
      (FFT samples with a Lipschitz bound between them,
      :func:`analysis.polystab._circle_count`); the cells left take every
      root's disjoint discs (core degree <= 16), then both roots of a
      near-double pair with one count (:mod:`analysis.polycluster`);
    * other groups (two parameters moving two coefficients): up to core
      degree 16 the **all-roots route**, every root polished by Newton's
      method from exact roots on a coarse sub-grid (every 8th cell along each
      axis) and certified by disjoint inclusion discs (cells where they do
      not separate, e.g. the lifted loop's multiple deadbeat roots at 0 at
      ``k_d = 0``: the dominant roots' discs and one count of the roots
      inside a circle below them, :mod:`analysis.polycluster`); above it the
      **nodes route**: Newton on the dominant root from the nearest coarse
      node, certified by Rouche's theorem against the node's polynomial on a
      separating circle (then the all-roots certificate).  On grids of long
      delay lines ``z^e T(z) + B(z)`` (the N = 1 human loops) every cell
      first tries Rouche against its own top part ``z^e T`` and, for a
      constant tail, the cluster stage with an exact count by the crossings
      of the delay ring (:mod:`analysis.polydelay`; route ``"delay line"``);
      the nodes serve the cells left.

    Cells that do not certify (at a double dominant root; above core
    degree 16 also exactly at a switch between two roots of equal modulus)
    fall back to the eigenvalues
    of their closed-loop matrices (:func:`symbolic.plant_arrays`, as
    ``"eigvals"``; companion matrices of the long delay lines' badly scaled
    coefficients lose digits), counted in ``GainMap.method``.  Tested against
    ``"eigvals"`` and 40-digit roots.  The certificates take the closed
    form's own rounding bound into their allowance; a group whose
    coefficients cancel to near zero (bound above ``1e-12``) takes eigvals.

Verdicts: ``loop_spectral_radius(..., verdict=True)`` (and every gain map,
:attr:`analysis.gainmap.GainMap.proved`) says per point whether
``stable = rho < 1`` is proved (:class:`RadiusVerdict`): a certified radius
more than its tolerance from 1, else a certified count of the zeros inside
the unit circle (the fallback cells, cells within the tolerance of 1:
:func:`analysis.polyradius._verdicts`), else the exact root at ``z = 1`` of a
loop without error feedback (:func:`_unit_root_rows`).  On the eigenvalue
route (``method="eigvals"``, loops without closed form: the controller's
elements, coupled m x m fixtures) the radius is the eigenvalue one, never
certified, and the verdict is proved per point by a certificate of the
closed-loop matrix ``A`` itself (:mod:`analysis.matrix_verdict`: first the
powers ``A^k``, ``k = 2^j``, with an entrywise bound ``E`` of their error,
``rho(|A^k| + E) < 1`` proving ``rho < 1`` and ``|tr A^k| > n`` proving
``rho > 1``; on the points left a Stein certificate, ``P - A^T P A > 0``
with ``P > 0`` proving ``rho < 1``, with ``x^T P x < 0`` ``rho > 1``; the
rounding bounded, for ``A`` as computed and every ``A + dA`` with ``|dA| <=
1e-11 |A|`` entrywise); points near ``|rho| = 1`` (with an ill-conditioned
eigenbasis) stay not proved.

``"auto"`` takes the polynomial route where the closed form exists (every
paper model, including the human user with the sensor slower than the
servo: :func:`symbolic.plants._lifted_coefficients`), else eigvals.  The
exact stable set comes from :mod:`analysis.stability`, not from the grid.

Memory: the per-chunk stacks are capped (~64 MB of matrices, ~8 MB per
root array, coefficients kept between the two passes of the polynomial
route up to 64 MB), the outputs of a 1000 x 1000 map are 25 MB; the peak
traced memory of a 1000 x 1000 map is ~95 MB (``scripts/bench.py``).  The timing
keywords fix the model structure (its state dimension) and are scalars of
:func:`symbolic.plant_arrays`; a map with a timing axis is evaluated as one
batched group per value of that axis.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from models.params import ARM_KEYWORDS, CONTROLLER_KEYWORDS, TASKS, USERS, paper_design

from . import polyprofile as _prof
from .polyradius import _CHUNK_BYTES, _radius_of_coefficients, _Rows, _slices
from .polystab import _RHO_TOL

__all__ = ["loop_spectral_radius", "RadiusVerdict"]


class RadiusVerdict(NamedTuple):
    """Per-point stability verdict of :func:`loop_spectral_radius` with
    ``verdict=True`` (arrays of the radius' shape).

    Attributes
    ----------
    stable : ndarray of bool
        Asymptotically stable: ``rho < 1``, except at points whose radius is
        not certified and whose verdict a certified zero count decided (the
        count wins; ``rho`` stays the eigenvalue one).
    proved : ndarray of bool
        The verdict is proved: a certified radius with ``|rho - 1| >
        1e-9 max(1, rho)`` (its certified error, ``analysis.polystab._RHO_TOL``),
        a certified count of the zeros in ``|z| < 1``, or the exact root at
        ``z = 1`` of a loop without error feedback (``k_d = 0``, no operator
        feedback).  On eigenvalues (``method="eigvals"``, loops without
        closed-form coefficients): a power or Stein certificate of the
        closed-loop matrix (:mod:`analysis.matrix_verdict`), for that matrix
        and every ``A + dA`` with ``|dA| <= 1e-11 |A|`` entrywise.
    radius_certified : ndarray of bool
        ``rho`` itself is certified to ``1e-9 max(1, rho)`` (False where it
        fell back to eigenvalues).
    note : str
        How many points are not proved and what decided the others.
    n_counted : int
        Points whose verdict a certified zero count proved.
    n_unit_root : int
        Points proved by the exact root at ``z = 1``.
    n_stein : int
        Points of an eigenvalue route whose verdict a certificate of the
        closed-loop matrix proved (:mod:`analysis.matrix_verdict`: a power
        certificate, else a Stein certificate).
    """

    stable: np.ndarray
    proved: np.ndarray
    radius_certified: np.ndarray
    note: str
    n_counted: int = 0
    n_unit_root: int = 0
    n_stein: int = 0

#: Every keyword of the canonical model besides task and user.
_KEYWORDS = ("c", "c_tau", "k_d", "force", "servo_period", "servo_delay",
             "sensor_period", "sensor_latency", "human_gain", "human_delay",
             "error_scale") + ARM_KEYWORDS + CONTROLLER_KEYWORDS

#: Keywords that fix the structure of the linear model (scalars).
_TIMING = ("servo_period", "servo_delay", "sensor_period", "sensor_latency",
           "human_delay")

#: Smallest state dimension for which ``method="auto"`` takes the polynomial
#: route.  Measured on the 2-core machine (200 x 200 maps, warm caches, CPU
#: time): the dominant-root route against eigvals is 1.5x faster at 1 state,
#: 3x at 2 (13 against 41 ms), 24x at 6 (11 against 260 ms), 20x at 11;
#: the all-roots route as fast as eigvals at 3 states, 2x faster at 5 and
#: 11x at 47 (1.7 against 18.6 s).
_POLY_MIN_STATES = 1


def _plant_arrays(task, user, **kw):
    from symbolic.plants import plant_arrays

    from .coupled import closed_arrays, is_coupled

    if is_coupled(task, user):  # the m x m closed loop (analysis.coupled)
        return closed_arrays(task, user, **kw)
    return plant_arrays(task, user, kind="closed", **kw)


def _model_step(task, user, timing, first):
    """``plant_arrays(...).dt`` of the point ``first`` without its matrices:
    the same checks before it (:func:`symbolic.plant_inputs._validate`, the
    arm's terms) and the same step (the servo period, or the sensor period
    when the sensor is slower)."""
    from symbolic.plant_inputs import _arm_terms, _as_task, _validate

    task = _as_task(task)
    kw = dict(_PLANT_DEFAULTS, **timing, **first)
    arm = _arm_terms(task, user, kw["arm_mass"], kw["arm_damping"], kw["arm_stiffness"],
                     kw["lever_arm"], kw["servo_period"])
    return float(_validate(task, user, kw["c"], kw["c_tau"], kw["k_d"], kw["force"],
                           kw["human_gain"], kw["error_scale"], kw["servo_period"],
                           kw["servo_delay"], kw["sensor_period"], kw["sensor_latency"],
                           kw["human_delay"], arm=arm is not None)[4])


#: :func:`symbolic.plant_arrays`' defaults of the keywords :func:`_model_step` reads.
_PLANT_DEFAULTS = dict(servo_delay=0.0, sensor_period=None, sensor_latency=0.0,
                       human_gain=0.0, human_delay=0.0, error_scale=1.0, arm_mass=0.0,
                       arm_damping=0.0, arm_stiffness=0.0, lever_arm=0.1)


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
    if not (isinstance(task, str) and task in TASKS):
        from models.fixtures.registry import as_task

        task = as_task(task)  # a fixture (or its name), else ValueError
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


def _coefficients(task, user, timing, params, narrow=False, bound=False):
    """Closed-form coefficients and their relative rounding bound (or None);
    ``narrow``: only the columns that have a term (``(cols, values, width)``,
    :func:`symbolic.plants._structure_from`); ``bound``: a bound for every
    closed form (the short ones too, where two terms may cancel), not only
    for the lifted human loop's (``"max"``: its largest value only)."""
    from symbolic.plants import _structure_coefficients

    return _structure_coefficients(task, user, **timing, **params, narrow=narrow,
                                   bound=bound)


#: Largest relative error of closed-form coefficients the certificates take
#: on (widening their rounding allowance); a group above it (a coefficient
#: that cancels to near zero) takes the eigenvalue route.
_COEF_REL_MAX = 1e-12


class _CoefficientsTooInexact(Exception):
    """A closed-form coefficient's rounding bound exceeds ``_COEF_REL_MAX``."""


def _no_closed_form(exc):
    """True for the ValueError of :func:`_coefficients` saying that the model
    has no closed-form characteristic polynomial (then eigvals)."""
    return "method='structure'" in str(exc)


def _has_closed_form(task, user, timing, cont):
    """True when symbolic gives exact structural characteristic coefficients."""
    from .coupled import is_coupled

    if is_coupled(task, user):  # no scalar characteristic polynomial: eigvals
        return False
    try:
        _coefficients(task, user, timing,
                      {k: v.ravel()[:1] if v.ndim else v for k, v in cont.items()})
    except ValueError as exc:
        if _no_closed_form(exc):
            return False
        raise
    return True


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
    ``"all roots"``, ``"nodes"``, ``"delay line"``, ``"zero"``.
    """
    # scalars stay scalars (the closed forms then do less array work); the
    # flattened copies are made only when a chunk or a fallback needs them
    flat_ = {}

    def flat():
        if not flat_:
            flat_.update({k: (float(v) if v.ndim == 0
                              else np.broadcast_to(v, shape).reshape(-1))
                          for k, v in cont.items()})
        return flat_

    size = int(np.prod(shape))
    # a 2-D grid (a map): a chunk of whole rows takes each parameter at its
    # own shape, (1, nx) or (rows, 1), so that what depends on one axis only
    # (the cone's rotation factors on the force axis) is computed once per
    # value of that axis, not once per cell; elementwise, so the same values
    grid = None
    if len(shape) == 2 and shape[0] > 1:
        grid = {k: (float(v) if v.ndim == 0 else v.reshape((1,) * (2 - v.ndim) + v.shape))
                for k, v in cont.items()}

    def sub_params(ix):
        if grid is not None and isinstance(ix, slice):
            a, b, st = ix.indices(size)
            nx = shape[1]
            if st == 1 and a % nx == 0 and b % nx == 0 and b > a:
                r0, r1 = a // nx, b // nx
                return {k: (v if np.ndim(v) == 0 or v.shape[0] == 1 else v[r0:r1])
                        for k, v in grid.items()}
        return {k: (v if np.ndim(v) == 0 else v[ix]) for k, v in flat().items()}

    worst = [0.0]

    def compute(ix):
        with _prof.stage("coefficients", len(range(*ix.indices(size)))
                         if isinstance(ix, slice) else np.size(ix)):
            return _compute(ix)

    def _compute(ix):
        # the columns that have a term only (polyradius._Rows: the others are
        # exact zeros), the dense rows' values bitwise
        # with every closed form's rounding bound: a short form's two terms can
        # cancel (up to ~1e3 times the certificates' default box, audit5)
        (cols, vals, width), rel = _coefficients(task, user, timing, sub_params(ix),
                                                 narrow=True, bound="max")
        if rel is not None:
            worst[0] = max(worst[0], float(rel.max(initial=0.0)))
        m = len(range(*ix.indices(size))) if isinstance(ix, slice) else np.size(ix)
        if rel is not None and not worst[0] <= _COEF_REL_MAX:
            # the rows of a chunk that is the whole group go along: the
            # verdict's count reuses them (the lifted loop's ~10 ms a call)
            whole = isinstance(ix, slice) and m == size
            raise _CoefficientsTooInexact(worst[0], (cols, vals, width) if whole else None)
        if _prof._REC is not None:  # the rows written once (the lifted form's
            # bound is one value a column: symbolic.plant_lifted._narrow_max)
            _prof.work("r", vals.size, 1)
        # all-scalar groups: one row; a grid chunk's (rows, nx, t): a view
        vals = vals.reshape(-1, cols.size) if vals.ndim > 2 else vals
        return _Rows(cols, np.broadcast_to(vals, (m, cols.size)), width)

    def fallback(pos):  # eigenvalues of the stacked closed-loop matrices
        out = np.empty(pos.size)
        for sl in _slices(pos.size, 4096):
            sub = {k: (v if np.ndim(v) == 0 else v[pos[sl]]) for k, v in flat().items()}
            A = np.asarray(_plant_arrays(task, user, **timing, **sub).A)
            out[sl] = np.broadcast_to(_radius_of_stack(A.reshape(-1, *A.shape[-2:])),
                                      (sl.stop - sl.start,))
        return out

    rho, nfb, route, v = _radius_of_coefficients(compute, shape, chunk_cells, progress,
                                                 coef_rel=lambda: worst[0],
                                                 fallback=fallback, verdict=True)
    _unit_root_rows(task, user, timing, cont, shape, rho, v)
    return rho, nfb, route, v


def _unit_root_rows(task, user, timing, cont, shape, rho, v):
    r"""The structural proof of a root exactly at ``z = 1``.

    For the paper's two tasks the fixture loop gain has the factors ``k_d``
    and ``c_tau - 1`` (:func:`symbolic.derive.linearise`: ``beta_m = -F c
    k_d (c_tau - 1) / (k_d - 1)``, so ``a = -s beta_m`` and the closed
    forms' term ``T a`` are exactly 0 at ``k_d = 0`` or ``c_tau = 1``), and
    with no operator feedback (the
    perfect user, or the human with ``human_gain = 0`` and no arm: ``T h =
    0``) every term of the closed forms of
    :func:`symbolic.characteristic_coefficients` but ``z^{n-1} (z - 1)``
    carries one of those factors.  At such a cell ``p(z) = z^{n-1} (z -
    1)`` exactly: one root at 1, the others at 0, ``rho = 1`` exactly (no
    error feedback: the error integrates), not asymptotically stable.  The
    cell's computed closed-form coefficients are checked to be exactly
    ``[1, -1, 0, ...]`` before the verdict and ``rho = 1`` are taken as
    proved (a loop whose closed form is not of that form keeps its own
    verdict).  Updates ``rho`` and the verdict ``v`` in place; adds
    ``n_unit_root`` to ``v``.
    """
    v["n_unit_root"] = 0
    if not isinstance(task, str):  # a fixture: its own derivation, not covered
        return
    # T a = 0 exactly: the factor k_d, or c_tau - 1 (c_tau = 1: no compliance
    # across the preferred direction, no correction)
    kd0, ct1 = np.asarray(cont["k_d"]) == 0.0, np.asarray(cont["c_tau"]) == 1.0
    if not (kd0.any() or ct1.any()):  # compared on the axes, not per cell
        return
    cand = np.broadcast_to(kd0, shape) | np.broadcast_to(ct1, shape)
    cand &= ~v["proved"]
    if user == "human":  # only without operator feedback
        if any(float(timing.get(k, 0.0)) != 0.0
               for k in ("arm_mass", "arm_damping", "arm_stiffness")):
            return
        cand = cand & (np.broadcast_to(cont.get("human_gain", 0.0), shape) == 0.0)
    pos = np.flatnonzero(cand.reshape(-1))
    if not pos.size:
        return
    unit = v.get("unit_rows")
    if unit is not None:
        # the verdicts checked every cell not proved on the same closed-form
        # rows (analysis.polyradius._verdicts: its rows are the dense ones'
        # values, bitwise), so the rows need not be computed again here
        ok = np.zeros(cand.size, dtype=bool)
        ok[unit] = True
        ok = ok[pos]
    else:
        sub = {k: (float(val) if np.ndim(val) == 0
                   else np.broadcast_to(val, shape).reshape(-1)[pos])
               for k, val in cont.items()}
        coef, _ = _coefficients(task, user, timing, sub)
        coef = np.asarray(coef, dtype=float)
        coef = np.broadcast_to(coef, (pos.size, coef.shape[-1]))
        ok = (coef[:, 0] == 1.0) & (coef[:, 1] == -1.0) & np.all(coef[:, 2:] == 0.0,
                                                                   axis=1)
    if not np.any(ok):
        return
    got = np.unravel_index(pos[ok], shape) if shape else ()
    rho[got] = 1.0
    v["stable"][got] = False
    v["proved"][got] = True
    v["certified"][got] = True
    v["n_unit_root"] = int(np.count_nonzero(ok))


def _radius_eigvals(task, user, timing, cont, shape, n, chunk_cells, progress,
                    proved=None):
    """Spectral radius by batched eigenvalues of the stacked ``A``;
    ``proved`` (a bool array of ``size`` points, optional) receives the
    matrix certificates' verdicts (:func:`_stein_proved`)."""
    size = int(np.prod(shape))
    flat = {k: np.broadcast_to(v, shape).reshape(-1) for k, v in cont.items()}
    rho = np.empty(size)
    for sl in _slices(size, _chunk_for(n, chunk_cells)):
        pa = _plant_arrays(task, user, **timing, **{k: v[sl] for k, v in flat.items()})
        A = np.asarray(pa.A).reshape(-1, n, n)
        rho[sl] = _radius_of_stack(A)
        if proved is not None:
            proved[sl] = _stein_proved(A, rho[sl])
        if progress is not None:
            progress(sl.stop - sl.start)
    return rho.reshape(shape)


def _stein_allowed(task, user, timing, cont, shape):
    """Per point (flat, or None: every point): whether ``plant_arrays``' matrix
    is within the Stein certificate's allowance of the exact parameters'.

    The cone's rotation factors ``kappa`` enter ``A`` as computed; where the
    turn per tick is large their absolute rounding
    (:func:`symbolic.plant_inputs._rotation_error`) is not small against
    ``kappa`` itself (``cos`` near zero), so ``|dA| <= MATRIX_ETA |A|`` does
    not hold for those entries and a Stein verdict would prove only the
    rounded matrix (audit6: a false "proved stable" at a relative error of
    10 on the entry).  Points whose factors' relative rounding exceeds
    ``MATRIX_ETA / 4`` get no Stein verdict.  Fixtures' factors (quadrature)
    are not covered by this check."""
    if not (isinstance(task, str) and task == "rcm"):
        return None
    from symbolic.plant_inputs import _rotation_error
    from symbolic.timing import structure_of

    from .matrix_verdict import MATRIX_ETA

    T = float(timing.get("servo_period"))
    st = structure_of(**{k: timing[k] for k in _TIMING if k in timing})
    size = int(np.prod(shape))
    F = np.broadcast_to(np.asarray(cont["force"], dtype=float), shape).reshape(-1)
    c = np.broadcast_to(np.asarray(cont["c"], dtype=float), shape).reshape(-1)
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    age = np.concatenate([d + L * N + np.arange(N), [d]]).astype(float)
    x = F * T * c
    with np.errstate(divide="ignore", invalid="ignore"):
        kap = 2.0 * np.sin(0.5 * x)[:, None] * np.cos(age * x[:, None] + 0.5 * x[:, None]) \
            / x[:, None]
        dkm, dkh = _rotation_error(task, dict(force=F, c=c), (size,), st, T,
                                   kap[:, :N], kap[:, N])
        rel = np.max(np.concatenate([dkm, dkh[:, None]], axis=1) / np.abs(kap), axis=1)
    return rel <= 0.25 * MATRIX_ETA


def _stein_proved(A, rho):
    """Per matrix of the stack ``A``: the verdict ``rho < 1`` (``rho`` from
    ``numpy.linalg.eigvals``, kept bitwise) is proved by a power or Stein
    certificate (:func:`analysis.matrix_verdict.matrix_verdicts`, covering
    ``|dA| <= MATRIX_ETA |A|`` entrywise) on the same side."""
    from .matrix_verdict import matrix_verdicts

    with _prof.stage("matrix verdict", A.shape[0]):
        st, pr = matrix_verdicts(A)
    return pr & (st == (np.asarray(rho).reshape(-1) < 1.0))


_METHODS = ("auto", "eigvals", "polynomial")


def _spectral_radius(task, user, *, method="auto", chunk_cells=65536, progress=None,
                     verdict=False, **params):
    """Worker of :func:`loop_spectral_radius`: ``(rho, step, note,
    n_fallback)``; with ``verdict=True`` a fifth item, the per-cell
    :class:`RadiusVerdict`."""
    if method not in _METHODS:
        raise ValueError(f"method={method!r} is not one of {_METHODS}")
    p = _resolve(task, user, params)
    chunk_cells = _check_count(chunk_cells, "chunk_cells")
    # scalars of one plant structure: the timing, and the operator's arm
    scal = _TIMING + ARM_KEYWORDS + CONTROLLER_KEYWORDS
    from models._checks import broadcast_shapes_named, real_array

    cont = {k: real_array(v, k) for k, v in p.items() if k not in scal}
    timing = {k: p[k] for k in scal if k in p}
    shape = broadcast_shapes_named(**{k: v.shape for k, v in cont.items()})
    # scalars as Python floats: the range checks' fast path (~6 us each
    # otherwise), the same validated values
    first = {k: v.ravel()[:1] if v.ndim else float(v) for k, v in cont.items()}
    from .coupled import is_coupled

    coupled = is_coupled(task, user)
    probe = None
    if method == "eigvals" or coupled or int(np.prod(shape)) == 0:
        probe = _plant_arrays(task, user, **timing, **first)
        n, step = probe.A.shape[-1], float(probe.dt)
    if int(np.prod(shape)) == 0:
        out = np.zeros(shape), step, "empty", 0
        return (*out, _no_proof(out[0], "empty")) if verdict else out

    # "auto": the closed form where it exists, found by trying it (its first
    # chunk raises at once, before any progress, when there is none), not by
    # a one-cell trial of its own (~0.1 ms a call); the closed form validates
    # every point as plant_arrays does (symbolic.plant_inputs._validate, the
    # arm's terms), so its route needs no probe of the matrices (~60-80 us):
    # only the model step, plant_arrays' own expression (_model_step)
    use_poly = method == "polynomial" or (method == "auto" and not coupled and (
        probe is None or n >= _POLY_MIN_STATES))
    inexact = None
    if use_poly:
        try:
            rho, nfb, route, v = _radius_polynomial(task, user, timing, cont, shape,
                                                    chunk_cells, progress)
            step = _model_step(task, user, timing, first)
        except _CoefficientsTooInexact as exc:
            use_poly, inexact = False, float(exc.args[0])
            rows = exc.args[1] if len(exc.args) > 1 else None
        except ValueError as exc:
            if method != "auto" or not _no_closed_form(exc):
                raise
            use_poly = False
    if use_poly:
        how = {"dominant": "certified dominant root (Newton + Schur-Cohn interval "
                           "certificates)",
               "all roots": "certified Newton on all roots (where a multiple inner root "
                            "keeps the discs from separating: the dominant roots' discs "
                            "and one root count, analysis.polycluster)",
               "nodes": "certified dominant root (Newton from coarse nodes, Rouche "
                        "certificates against them)",
               "delay line": "certified dominant root (Newton from coarse nodes, Rouche "
                             "certificates against them, after Rouche against each "
                             "cell's own top part z^e T and a count by the crossings "
                             "of the delay ring, analysis.polydelay)",
               "zero": "all roots at z = 0"}[route]
        note = (f"{how} of the closed-form characteristic polynomial "
                f"(tolerance {_RHO_TOL:g} max(1, rho)); {nfb} points fell back to "
                f"eigenvalues of the closed-loop matrices")
        if not verdict:
            return rho, step, note, nfb
        n_np = int(np.size(v["proved"]) - np.count_nonzero(v["proved"]))
        vnote = (f"{n_np} of {int(np.size(rho))} points not proved; "
                 f"{v['n_counted']} decided by a certified zero count in |z| < 1"
                 + (f", {v['n_unit_root']} by the exact root at z = 1 (k_d = 0 or "
                    f"c_tau = 1, no operator feedback)" if v["n_unit_root"] else ""))
        return rho, step, note, nfb, RadiusVerdict(
            stable=v["stable"], proved=v["proved"], radius_certified=v["certified"],
            note=vnote, n_counted=int(v["n_counted"]), n_unit_root=int(v["n_unit_root"]))
    # eigenvalue radii; with verdict (and no count to come) the Stein
    # certificates of the same matrices (analysis.matrix_verdict)
    if probe is None:
        probe = _plant_arrays(task, user, **timing, **first)
        n, step = probe.A.shape[-1], float(probe.dt)
    stein = np.zeros(int(np.prod(shape)), dtype=bool) if verdict else None
    if int(np.prod(shape)) == 1:  # one point (a map's design point): the probe is it
        A1 = np.asarray(probe.A).reshape(-1, n, n)
        rho = _radius_of_stack(A1).reshape(shape)
        if stein is not None:
            stein[:] = _stein_proved(A1, rho)
        if progress is not None:
            progress(1)
    else:
        rho = _radius_eigvals(task, user, timing, cont, shape, n, chunk_cells, progress,
                              stein)
    if stein is not None:  # the matrix within the certificate's allowance (audit6)
        allowed = _stein_allowed(task, user, timing, cont, shape)
        if allowed is not None:
            stein &= allowed
    note = "batched numpy.linalg.eigvals of the stacked closed-loop A"
    if inexact is not None:
        note += (f" (closed-form coefficients rounded to a relative {inexact:.2g} > "
                 f"{_COEF_REL_MAX:g}: not certified)")
    if not verdict:
        return rho, step, note, 0
    if inexact is not None:  # too inexact for a certified radius; a count may do
        return rho, step, note, 0, _inexact_verdict(task, user, timing, cont, shape, rho,
                                                    inexact, rows, stein.reshape(shape))
    why = ("method='eigvals'" if method == "eigvals" else
           "no closed-form characteristic polynomial")
    return rho, step, note, 0, _stein_verdict(rho, stein.reshape(shape), why)


def _stein_verdict(rho, proved, why):
    """The :class:`RadiusVerdict` of eigenvalue radii with the matrix
    certificates' ``proved`` (:func:`_stein_proved`); the radius is not
    certified."""
    from .matrix_verdict import MATRIX_ETA

    rho = np.asarray(rho)
    n_np = int(rho.size - np.count_nonzero(proved))
    return RadiusVerdict(
        stable=rho < 1.0, proved=proved, radius_certified=np.zeros(rho.shape, dtype=bool),
        note=(f"{n_np} of {int(rho.size)} points not proved (eigenvalue radii, not "
              f"certified: {why}; verdict proved by a certificate of the closed-loop "
              f"matrix: powers A^k, k = 2^j, with an entrywise error bound E "
              f"(rho(|A^k| + E) < 1, or |tr A^k| > n), else a Stein certificate "
              f"P - A^T P A > 0 with P > 0 or x^T P x < 0; rounding bounded, for the "
              f"matrix and every A + dA with |dA| <= {MATRIX_ETA:g} |A| entrywise: "
              f"analysis.matrix_verdict)"),
        n_stein=int(np.count_nonzero(proved)))


def _inexact_verdict(task, user, timing, cont, shape, rho, rel, rows=None, stein=None):
    """The verdict of a group whose closed-form coefficients are rounded to a
    relative ``rel > _COEF_REL_MAX`` (radius by eigenvalues, not certified):
    a certified count of the zeros in ``|z| < 1`` over the box widened by
    the coefficients' own bound (:func:`analysis.polyradius._count_verdicts`)
    proves the verdict where it decides; the count wins over ``rho < 1``.
    ``rows``: the group's narrow coefficient rows ``(cols, vals, width)``
    when already computed (their bound is ``rel``)."""
    from .polyradius import _count_verdicts

    size = int(np.prod(shape))
    if rows is not None:
        cols, vals, width = rows
        vals = np.asarray(vals, dtype=float)
        vals = np.broadcast_to(vals.reshape(-1, cols.size), (size, cols.size))
        dense = np.zeros((size, int(width)))
        dense[:, cols] = vals
        st, ok = _count_verdicts(dense, rel)
        stable = np.where(ok, st, np.asarray(rho < 1.0).reshape(-1))
        return _inexact_note(shape, stable, ok, rel, rho, stein)
    flat = {k: (float(v) if np.ndim(v) == 0 else np.broadcast_to(v, shape).reshape(-1))
            for k, v in cont.items()}
    stable = np.asarray(rho < 1.0).reshape(-1).copy()
    proved = np.zeros(size, dtype=bool)
    for sl in _slices(size, 4096):
        sub = {k: (v if np.ndim(v) == 0 else v[sl]) for k, v in flat.items()}
        coef, r = _coefficients(task, user, timing, sub, bound=True)
        m = sl.stop - sl.start
        coef = np.asarray(coef, dtype=float)
        coef = np.broadcast_to(coef, (m, coef.shape[-1]))
        crel = 0.0 if r is None else float(np.max(r, initial=0.0))
        if not np.isfinite(crel):
            continue
        st, ok = _count_verdicts(coef, crel)
        seg = stable[sl]
        seg[ok] = st[ok]
        proved[sl] = ok
    return _inexact_note(shape, stable, proved, rel, rho, stein)


def _inexact_note(shape, stable, proved, rel, rho=None, stein=None):
    """The :class:`RadiusVerdict` of :func:`_inexact_verdict`: the count's
    verdicts, and where the count decides nothing the power or Stein
    certificate of the closed-loop matrix (``stein``: :func:`_stein_proved`, on the side of
    ``rho < 1``; it needs no coefficients)."""
    from .matrix_verdict import MATRIX_ETA

    size = int(np.prod(shape))
    stable, proved = stable.reshape(shape), proved.reshape(shape)
    n_count = int(np.count_nonzero(proved))
    n_stein = 0
    if stein is not None:
        add = np.asarray(stein).reshape(shape) & ~proved
        n_stein = int(np.count_nonzero(add))
        if n_stein:
            stable = np.where(add, np.asarray(rho).reshape(shape) < 1.0, stable)
            proved = proved | add
    n_np = size - n_count - n_stein
    return RadiusVerdict(
        stable=stable, proved=proved,
        radius_certified=np.zeros(shape, dtype=bool),
        note=(f"{n_np} of {size} points not proved (eigenvalue radii, not certified: "
              f"closed-form coefficients too inexact, rounded to a relative {rel:.2g}; "
              f"{n_count} decided by a certified zero count in |z| < 1 over that "
              f"rounding" + (f", {n_stein} by a power or Stein certificate of the "
                             f"closed-loop matrix (analysis.matrix_verdict, every A + dA "
                             f"with |dA| <= "
                             f"{MATRIX_ETA:g} |A|)" if n_stein else "") + ")"),
        n_counted=n_count, n_stein=n_stein)


def _no_proof(rho, why):
    """The :class:`RadiusVerdict` of eigenvalue radii: nothing proved."""
    rho = np.asarray(rho)
    no = np.zeros(rho.shape, dtype=bool)
    return RadiusVerdict(stable=rho < 1.0, proved=no, radius_certified=no.copy(),
                         note=f"{int(rho.size)} of {int(rho.size)} points not proved "
                              f"(eigenvalues, not certified: {why})")


def loop_spectral_radius(task, user, *, method="auto", chunk_cells=65536,
                         progress=None, verdict=False, **params):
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
    verdict : bool, optional
        Also return the per-point :class:`RadiusVerdict` (stable, proved,
        radius certified) as a third item.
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
    verdict : RadiusVerdict
        Only with ``verdict=True``: which points' stable/unstable verdict
        is proved (see Notes).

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
    exceeds the tolerance; ``verdict=True`` says so per point and proves
    the others where it can: points that fell back to eigenvalues (near a
    double dominant root) or lie within the tolerance of 1 get a certified
    count of the zeros inside the unit circle
    (:func:`analysis.polyradius._verdicts`), and a loop without error
    feedback (``k_d = 0`` exactly, the perfect user or an operator of zero
    gain without arm) has its root at ``z = 1`` exactly
    (:func:`_unit_root_rows`).  A point where neither decides (a root on the
    unit circle to within rounding) is not proved.  On eigenvalues the
    verdict (not the radius) is proved by a power or Stein certificate of
    each point's closed-loop matrix where one holds
    (:func:`analysis.matrix_verdict.matrix_verdicts`).

    >>> rho, step, v = loop_spectral_radius("path", "perfect", k_d=[0.0, 0.1],
    ...                                     verdict=True)
    >>> v.stable.tolist(), v.proved.tolist(), float(rho[0])
    ([False, True], [True, True], 1.0)

    Examples
    --------
    No delays, ``N = 1``: ``rho = |1 - T a|`` (``T a = 0.4173994 g`` here).

    >>> rho, step = loop_spectral_radius("path", "perfect",
    ...                                  k_d=[0.5, 0.9], servo_delay=0.0,
    ...                                  sensor_period=1/300, sensor_latency=0.0)
    >>> [round(float(r), 6) for r in rho], round(step, 6)
    ([0.582601, 2.756594], 0.003333)
    """
    from models._checks import check_callback

    check_callback(progress, "progress", flag=False)
    out = _spectral_radius(task, user, method=method, chunk_cells=chunk_cells,
                           progress=progress, verdict=bool(verdict), **params)
    return (out[0], out[1], out[4]) if verdict else (out[0], out[1])


def _check_count(value, name, minimum=1, maximum=None):
    """:func:`models._checks.check_int` (kept for the callers' names)."""
    from models._checks import check_int

    return check_int(value, name, minimum, maximum)
