r"""Gain maps: stability and convergence over two design parameters.

:func:`gain_map` evaluates the linearised closed loop of
:func:`symbolic.closed_loop` on a 2-D grid of any two of

======================  ==========================  =====================
keyword                 meaning                     unit
======================  ==========================  =====================
``k_d``                 closed-loop gain, eq. (11)  1
``force``               user force (torque)         N (path), N m (rcm)
``c_tau``               non-preferred compliance    1
``c``                   admittance gain             m/(N s), rad/(N m s)
``servo_period``        servo period ``T``          s
``servo_delay``         servo delay                 s (whole ticks)
``sensor_period``       sensor frame period         s (whole ticks)
``sensor_latency``      sensor latency              s (whole frames)
``human_gain``          operator gain ``K_h``       N/m (path), N m/rad
``human_delay``         operator delay              s (whole ticks)
``error_scale``         measured-error unit         1/m (path), 1/rad
``arm_mass``            operator's arm mass         kg (human user)
``arm_damping``         operator's arm damping      N s/m (human user)
``arm_stiffness``       operator's arm stiffness    N/m (human user)
``lever_arm``           cone: centre to hand        m
======================  ==========================  =====================

(every keyword of :func:`symbolic.closed_loop` and the operator's arm), with
every other keyword fixed (default: :func:`models.params.paper_design`).
Each cell gets the spectral radius ``rho`` of the (lifted) closed-loop
matrix, whether it is asymptotically stable (``rho < 1``), whether that
verdict is proved (:attr:`GainMap.proved`: a certified radius farther than
its tolerance from 1, a certified zero count, or the exact root at ``z =
1``; on eigenvalues a power or Stein certificate of the cell's closed-loop
matrix, :mod:`analysis.matrix_verdict`), and the convergence time

.. math::  t_{100} = \Delta t \, \frac{\ln 100}{-\ln \rho},

the time for the error envelope to fall by a factor of 100 (``Delta t`` the
model step: the sensor period, which is the servo period when ``N = 1``;
``inf`` where ``rho >= 1``, 0 where ``rho = 0``).  The exact stable pieces
in the ``y`` parameter at every ``x`` value (the stability boundary) come
from :mod:`analysis.stability` (D-decomposition, exact to its stated
tolerance), independently of the grid.

Evaluation
----------
The cells' spectral radii come from :func:`analysis.spectral.loop_spectral_radius`
(batched eigenvalues, or the certified polynomial routes of :mod:`analysis.polyradius`
on the kernels of :mod:`analysis.polystab`), evaluated in batches, never one
python-control object per cell.  Plotting is in :mod:`analysis.plotting`, atomic
file writing in :mod:`analysis.io`.

Modules
-------
This module is the public face and holds the map itself (:func:`gain_map`);
the axes (:data:`AXES`, domains, units, whole-tick grids, size limits) are in
:mod:`analysis.map_axes`, the result :class:`GainMap` in
:mod:`analysis.map_result`, the exact boundary in :mod:`analysis.map_boundary`,
the files in :mod:`analysis.mapfiles` and the figure in :mod:`analysis.plotting`.
Every name is importable from here as before.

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
* ``sensor_period`` as an axis is snapped to whole servo ticks and keeps the
  sensor latency as a fixed number of frames; it cannot be combined with
  ``servo_period`` or ``sensor_latency``.
* The timing and arm keywords fix the model's structure or enter it as
  scalars: a map is evaluated as one batched group per value of such an
  axis.  The exact boundary is computed for every ``y`` that
  :func:`analysis.stability.stable_intervals` scans (``k_d``, ``force``,
  ``c_tau``, ``c``, ``human_gain``, ``error_scale``, the delays); for
  ``y`` one of ``servo_period``, ``sensor_period`` or an arm keyword it is
  not available (``GainMap.boundary_method`` says so).

Size limits
-----------
An axis has at most :data:`MAX_AXIS_CELLS` (4000) values and a map at most
:data:`MAX_CELLS` (4 000 000, the 2000 x 2000 map of issue 12) cells.  The
bounds come from memory and work: the outputs are ~25 bytes a cell in
memory (100 MB at 2000 x 2000) and ~60 bytes a cell of CSV (240 MB); the
47-state path/human map cost ~0.45 ms a cell on eigenvalues (2000 x 2000:
~30 min before issue 12's work on it); the exact boundary is one stable set
per ``x`` value, and 4000 values (a 4000 x 1000 strip has the cells of the
largest square map) are several per pixel of the 120-dpi figure.
``x=("force", 1, 10, 100000)`` (7 GB before) is refused naming the axis.

Design point
------------
``GainMap.paper_point`` is the design of the map's keywords (the paper's
values of the two axis parameters, :func:`models.params.paper_design`; no
operator arm: 0, lever arm 0.1 m; the fixed keywords elsewhere);
``paper_point_spectral_radius`` and ``paper_point_in_map`` say whether that
design is stable and whether it lies inside the map, so that a figure or a
script never drops an unstable or off-map design silently.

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

import math
from types import MappingProxyType

import numpy as np

from models.params import paper_design

from . import polyprofile as _prof
from .map_axes import (  # noqa: F401  (re-exported: boxmap, plotting, tests)
    _BOUNDARY_AXES,
    _DOMAIN,
    _LN100,
    _SCALAR_AXES,
    AXES,
    MAX_AXIS_CELLS,
    MAX_CELLS,
    _at_axis_value,
    _axis_values,
    _parse_axis,
    _timing_at_period,
    _timing_counts,
    _convergence_time_where,
    _whole_ticks,
    convergence_time,
    parameter_unit,
)
from .map_boundary import (  # noqa: F401  (re-exported: boxmap, tests)
    _BATCH_X,
    _boundary,
    _boundary_batch,
    _boundary_fast,
    _cells_disagree,
    _g_to_kd,
    _kd_to_g,
    _pieces_over,
    _scaled_pieces,
    _through_loop_gain,
)
from .map_result import GainMap, _readonly, _unpickle_gain_map  # noqa: F401
from .mapfiles import make_gain_map_files, save_gain_map, shared_time_range
from .plotting import plot_gain_map
from .spectral import (  # noqa: F401  (_plant_arrays, _TIMING: re-exported as before)
    _TIMING,
    _check_count,
    _plant_arrays,
    _resolve,
    _spectral_radius,
    loop_spectral_radius,
)

__all__ = [
    "AXES",
    "MAX_AXIS_CELLS",
    "MAX_CELLS",
    "GainMap",
    "gain_map",
    "loop_spectral_radius",
    "convergence_time",
    "parameter_unit",
    "plot_gain_map",
    "save_gain_map",
    "shared_time_range",
    "make_gain_map_files",
]


# ------------------------------------------------------------------ engine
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
    from models._checks import check_callback

    check_callback(progress, "progress")


def gain_map(task, user, *, x, y, method="auto", chunk_cells=65536, progress=None,
             boundary=True, y_spacing="linear", **fixed):
    """Stability, spectral radius and convergence time on a 2-D grid.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    x, y : tuple (name, lo, hi, n)
        Axis keyword (one of :data:`AXES`), range in SI units and number of
        values (in ``[2,`` :data:`MAX_AXIS_CELLS` ``]``, at most
        :data:`MAX_CELLS` cells in all).  Timing axes are snapped to whole
        ticks (see the module docstring).
    method : {"auto", "eigvals", "polynomial"}
        Spectral-radius method, see :func:`loop_spectral_radius`.
    chunk_cells : int, optional
        Cells per batched evaluation (capped by memory, ~64 MB).
    progress : bool or callable, optional
        ``True``: a tqdm bar on stderr, shown once the map has taken 1.5 s;
        a callable receives the number of cells finished after each chunk.
    boundary : bool, optional
        Compute the exact stable pieces in ``y`` at each ``x`` (default).
    y_spacing : {"linear", "logit"}, optional
        ``"logit"`` spaces a ``k_d`` axis uniformly in ``ln(k_d/(1 - k_d))``
        (needs ``0 < lo``; the plot then uses a logit scale), so that a
        boundary near ``k_d = 1`` (the cone's 0.9967) gets as many rows as
        the rest of the map.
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

    Notes
    -----
    An operator keyword of :data:`analysis.robust.BOX_KEYWORDS` given as a
    range ``(lo, hi)`` makes the map one for every operator in the box
    (:func:`analysis.boxmap.box_gain_map`: the robust ``k_d`` boundary,
    certified or not, and the worst sampled spectral radius).

    Memory, on glibc: this function leaves the process's allocator as it
    is.  The programs (``scripts/*.py``) first keep glibc's freed heap in
    the process (:func:`analysis.heap.keep_freed_heap`, up to 64 MB kept),
    which spares the human maps' page faults (the README rcm/human map:
    1 800-2 900 a map on glibc's defaults); a program calling this function gets
    the same by calling it once at its start, or with
    ``MALLOC_MMAP_THRESHOLD_=33554432 MALLOC_TRIM_THRESHOLD_=67108864`` in
    the environment.  The results are the same either way.
    """
    if any(isinstance(v, (tuple, list)) for v in fixed.values()):
        from .boxmap import box_gain_map

        return box_gain_map(task, user, x=x, y=y, method=method, chunk_cells=chunk_cells,
                            progress=progress, boundary=boundary, y_spacing=y_spacing,
                            **fixed)
    x = _parse_axis(x, "x")
    y = _parse_axis(y, "y")
    if x[3] * y[3] > MAX_CELLS:
        raise ValueError(
            f"x: n={x[3]} times y: n={y[3]} is {x[3] * y[3]} cells (allowed: at most "
            f"{MAX_CELLS}, analysis.gainmap.MAX_CELLS: 2000 x 2000)")
    if x[0] == y[0]:
        raise ValueError(f"x and y are both {x[0]!r}; choose two different parameters")
    for name in (x[0], y[0]):
        if name in fixed:
            raise TypeError(f"{name!r} is a map axis and cannot also be a fixed keyword")
    chunk_cells = _check_count(chunk_cells, "chunk_cells")
    params = _resolve(task, user, fixed)
    names = (x[0], y[0])
    if "servo_period" in names and ({"servo_delay", "human_delay", "sensor_latency",
                                     "sensor_period"} & set(names)):
        raise ValueError(
            "servo_period cannot be combined with a delay or sensor_period axis: with "
            "servo_period as an axis the delays are held in whole ticks"
        )
    if {"sensor_period", "sensor_latency"} <= set(names):
        raise ValueError(
            "sensor_period cannot be combined with a sensor_latency axis: with "
            "sensor_period as an axis the latency is held in whole frames"
        )
    st0 = _timing_counts(params)  # validates the fixed timing
    xs = _axis_values(*x, params)
    if y_spacing == "logit":
        if y[0] != "k_d" or not y[1] > 0.0:
            raise ValueError(f"y_spacing='logit' needs a k_d axis with lo > 0, got "
                             f"y={y!r}")
        lg = np.linspace(math.log(y[1] / (1 - y[1])), math.log(y[2] / (1 - y[2])), y[3])
        ys = 1.0 / (1.0 + np.exp(-lg))
        ys[0], ys[-1] = y[1], y[2]
    elif y_spacing == "linear":
        ys = _axis_values(*y, params)
    else:
        raise ValueError(f"y_spacing={y_spacing!r} is not one of 'linear', 'logit'")
    nx, ny = xs.size, ys.size
    # the paper's values; it has no operator arm (0, lever arm 0.1 m: the
    # linear model's defaults)
    paper = dict(paper_design(task, user), arm_mass=0.0, arm_damping=0.0,
                 arm_stiffness=0.0, lever_arm=0.1, virtual_mass=0.0,
                 force_filter_hz=math.inf, velocity_bandwidth_hz=math.inf)
    paper_point = (float(paper[x[0]]), float(paper[y[0]]))
    in_map = bool(xs[0] <= paper_point[0] <= xs[-1] and ys[0] <= paper_point[1] <= ys[-1])
    pp = _at_axis_value(_at_axis_value(dict(params), x[0], paper_point[0], st0),
                        y[0], paper_point[1], st0)
    try:
        with _prof.stage("paper point", 1):
            paper_rho, paper_proved = _design_point(task, user, method, pp)
    except ValueError:  # e.g. a paper value off the whole-tick grid
        paper_rho, paper_proved = math.nan, False

    rho = np.empty((ny, nx))
    step = np.empty((ny, nx))
    stable = np.empty((ny, nx), dtype=bool)
    proved = np.empty((ny, nx), dtype=bool)
    notes, n_fallback, n_counted, n_unit, eig_why = set(), 0, 0, 0, set()
    dts = set()  # the groups' model steps
    n_stein = 0
    label = task if isinstance(task, str) else f"fixture {task.name}"
    update, bar = _make_progress(progress, nx * ny, f"{label}/{user} map")
    try:
        timing_axes = [i for i, nm in enumerate(names) if nm in _SCALAR_AXES]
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
                _at_axis_value(p, name, val, st0)
            gx = xs[cols][None, :]
            gy = ys[rows][:, None]
            if x[0] not in tvals:
                p[x[0]] = gx
            if y[0] not in tvals:
                p[y[0]] = gy
            r, dt, note, nfb, v = _spectral_radius(task, user, method=method,
                                                   chunk_cells=chunk_cells,
                                                   progress=update, verdict=True, **p)
            notes.add(note.split(";")[0])
            dts.add(dt)
            n_fallback += nfb
            n_counted += v.n_counted
            n_unit += v.n_unit_root
            n_stein += v.n_stein
            if "(eigenvalues, not certified: " in v.note:
                eig_why.add(v.note.split("not certified: ", 1)[1].rstrip(")"))
            elif "(eigenvalue radii, not certified: " in v.note:
                eig_why.add(v.note.split("not certified: ", 1)[1].split(";")[0])
            if len(groups) == 1 and _fresh(r, rho):
                rho = r  # the route's own array (one group): no copy
            else:
                rho[rows, cols] = np.broadcast_to(r, rho[rows, cols].shape)
            stable[rows, cols] = np.broadcast_to(v.stable, stable[rows, cols].shape)
            proved[rows, cols] = np.broadcast_to(v.proved, proved[rows, cols].shape)
            step[rows, cols] = dt
    finally:
        if bar is not None:
            bar.close()
    if boundary:
        bnd, bmethod, bclosed = _boundary(task, user, x[0], y[0], xs, ys, params, rho)
    else:
        bnd, bmethod, bclosed = (), "not computed", ()
    fixed_out = {k: v for k, v in params.items() if k not in names}
    n_unproved = int(proved.size - np.count_nonzero(proved))
    method_note = (
        "spectral radius: " + " + ".join(sorted(notes))
        + f" ({n_fallback} of {nx * ny} cells fell back to eigenvalues; chunks of <= "
        f"{chunk_cells} cells); stable iff rho < 1 (or by the certified count where the "
        f"radius is not certified); t100 = step ln(100) / -ln(rho); "
        + _proof_note(n_unproved, nx * ny, n_counted, n_unit, eig_why, n_stein)
    )
    if "servo_period" in names:
        method_note += "; servo_period axis: delays held at " + ", ".join(
            f"{k}={v}" for k, v in st0.as_dict().items())
    if "sensor_period" in names:
        method_note += (f"; sensor_period axis: latency held at "
                        f"{st0.latency_frames} frames")
    return GainMap(
        task=task, user=user, x_name=x[0], y_name=y[0],
        x=_readonly(xs), y=_readonly(ys),
        x_unit=parameter_unit(x[0], task), y_unit=parameter_unit(y[0], task),
        stable=_frozen(stable), proved=_frozen(proved), spectral_radius=_frozen(rho),
        convergence_time_s=_frozen(_convergence_time_where(
            rho, float(next(iter(dts))) if len(dts) == 1 else step, stable)),
        step_s=_frozen(step), boundary=bnd, boundary_method=bmethod,
        boundary_closed=bclosed,
        fixed=MappingProxyType(fixed_out), paper_point=paper_point, method=method_note,
        paper_point_spectral_radius=paper_rho, paper_point_in_map=in_map,
        y_spacing=y_spacing, paper_point_proved=paper_proved,
    )


def _fresh(r, like):
    """True when the route's radii ``r`` can be the map's array as they are:
    a float64 array of the map's shape (the routes return arrays of their
    own, referenced nowhere else)."""
    return (isinstance(r, np.ndarray) and r.dtype == np.float64 and r.shape == like.shape
            and r.flags.c_contiguous and r.flags.writeable)


def _frozen(a):
    """``a`` (an array this map made and holds alone) made read-only, without
    the copy of :func:`analysis.map_result._readonly`."""
    a.flags.writeable = False
    return a


def _design_point(task, user, method, pp):
    """The design point's ``(rho, proved)`` (``pp``: every keyword at the
    point, scalars).

    First its own one-cell certificate (:func:`analysis.polypoint.point_verdict`:
    the certified radius and its proved verdict), for the methods of the
    closed form; where that proves nothing, the map's method on the one cell
    (``_spectral_radius(..., verdict=True)``: its radius, certified, or where
    not the eigenvalue radius the method falls back to, and its verdict's
    proof, by a count, the exact unit root or on eigenvalues a Stein
    certificate of its matrix, analysis.matrix_verdict).  A ValueError of the
    model is raised (the caller's NaN).

    CPU of the README main job's design points (min of 300 calls, three
    alternating processes with the certificate off and on, load 9.6-10.6, an
    earlier session's machine): rcm/perfect 0.60-0.62 ms by the map's route on
    the cell, 0.107 ms by the certificate; rcm/human 1.16-1.23 -> 0.150-0.152;
    path/perfect 0.61-0.65 -> 0.086-0.087; path/human 1.65-1.68 -> 0.38-0.40.
    Of these the closed-form coefficients of the one cell are 0.06-0.10 ms
    (0.21 ms for path/human's lifted loop), path/human's argument-principle
    count 0.065 ms. Session 23's machine (the closing notes' yardstick test
    runs about 1.9 times slower on it than on the first sessions'; load 6; min
    of 5 x 300 calls, and in brackets the map's "paper point" stage, min of 7
    maps, each after the one before): rcm/perfect 0.27 (0.35) ms, rcm/human
    0.37 (0.44), path/perfect 0.20 (0.27), path/human 0.89 (1.07); the
    coefficients with their bound
    (:func:`symbolic.plants._structure_coefficients`, its validation and
    rounding bound per call) 0.20, 0.23, 0.13 and 0.39 ms of these. The
    certificate holds at all four: the map's route never runs.
    """
    if method in ("auto", "polynomial"):
        from .polypoint import point_verdict

        got = point_verdict(task, user, pp)
        if got is not None:
            return got[0], True
    r_p, _, _, _, v_p = _spectral_radius(task, user, method=method, verdict=True, **pp)
    rho, proved = float(r_p), bool(v_p.proved)
    if proved and bool(v_p.stable) != (rho < 1.0):
        # an eigenvalue radius on the wrong side of the proved verdict
        rho = math.nextafter(1.0, 0.0) if bool(v_p.stable) else 1.0
    return rho, proved


def _proof_note(n_unproved, n_cells, n_counted, n_unit, eig_why=(), n_stein=0):
    """The method note's sentence on the cells' proofs (:attr:`GainMap.proved`)."""
    from .matrix_verdict import MATRIX_ETA

    stein = (f"{n_stein} by a certificate of the closed-loop matrix (powers A^k, "
             f"k = 2^j, with an entrywise error bound E: rho(|A^k| + E) < 1 or "
             f"|tr A^k| > n; else a Stein certificate P - A^T P A > 0 with P > 0 or "
             f"x^T P x < 0; rounding bounded, for A and every A + dA with |dA| <= "
             f"{MATRIX_ETA:g} |A| entrywise; analysis.matrix_verdict)")
    why = ", ".join(sorted(eig_why))
    if eig_why and n_unproved + n_stein == n_cells and not (n_counted or n_unit):
        # every group on eigenvalues: only the matrix certificates prove
        return (f"{n_unproved} of {n_cells} cells not proved (eigenvalues are not "
                f"certified: {why}; "
                + (stein if n_stein else "no certificate of the closed-loop "
                   "matrices holds") + ")")
    how = [f"eigenvalue radii, not certified, on some groups: {why}"] if eig_why else []
    if n_stein:
        how.append(stein)
    if n_counted:
        how.append(f"{n_counted} by a certified zero count in |z| < 1 (radius not "
                   f"certified there or within 1e-9 of 1)")
    if n_unit:
        how.append(f"{n_unit} by the exact root at z = 1 (k_d = 0 or c_tau = 1 without "
                   f"operator feedback: not asymptotically stable)")
    return (f"{n_unproved} of {n_cells} cells not proved (verdict proved where the "
            f"certified radius is more than 1e-9 max(1, rho) from 1"
            + ("; " + ", ".join(how) if how else "") + ")")
