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
The cells' spectral radii come from :func:`analysis.spectral.loop_spectral_radius`
(batched eigenvalues, or the certified polynomial routes of :mod:`analysis.polyradius`
on the kernels of :mod:`analysis.polystab`), evaluated in batches, never one
python-control object per cell.  Plotting is in :mod:`analysis.plotting`, atomic
file writing in :mod:`analysis.io`.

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

import csv
import io
import math
import numbers
import warnings
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from models.params import ARM_KEYWORDS, CONTROLLER_KEYWORDS, paper_design

from . import polyprofile as _prof
from .mapfiles import make_gain_map_files, save_gain_map, shared_time_range
from .plotting import plot_gain_map
from .spectral import (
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


#: Largest number of values of a map axis (see "Size limits").
MAX_AXIS_CELLS = 4000
#: Largest number of cells of a map (see "Size limits").
MAX_CELLS = 4_000_000

#: Parameters that can be a map axis: every keyword of the linear model.
AXES = ("k_d", "force", "c_tau", "c", "servo_period", "servo_delay",
        "sensor_period", "sensor_latency", "human_gain", "human_delay",
        "error_scale") + ARM_KEYWORDS + CONTROLLER_KEYWORDS

# Domain of each axis: (lo, lo_closed, hi, hi_closed).
_DOMAIN = {
    "k_d": (0.0, True, 1.0, False),
    "force": (0.0, False, math.inf, False),
    "c_tau": (0.0, True, 1.0, True),
    "c": (0.0, False, math.inf, False),
    "servo_period": (0.0, False, math.inf, False),
    "servo_delay": (0.0, True, math.inf, False),
    "sensor_period": (0.0, False, math.inf, False),
    "sensor_latency": (0.0, True, math.inf, False),
    "human_gain": (0.0, True, math.inf, False),
    "human_delay": (0.0, True, math.inf, False),
    "error_scale": (0.0, False, math.inf, False),
    "arm_mass": (0.0, True, math.inf, False),
    "arm_damping": (0.0, True, math.inf, False),
    "arm_stiffness": (0.0, True, math.inf, False),
    "lever_arm": (0.0, False, math.inf, False),
    "force_filter_hz": (0.0, False, math.inf, False),
    "virtual_mass": (0.0, True, math.inf, False),
    "velocity_bandwidth_hz": (0.0, False, math.inf, False),
}

#: Axes evaluated as one group per value (scalars of symbolic.plant_arrays).
_SCALAR_AXES = _TIMING + ARM_KEYWORDS + CONTROLLER_KEYWORDS

#: ``y`` axes with an exact boundary (scanned by analysis.stability).
_BOUNDARY_AXES = ("k_d", "force", "c_tau", "c", "human_gain", "error_scale",
                  "servo_delay", "sensor_latency", "human_delay")


_LN100 = math.log(100.0)


def parameter_unit(name, task):
    """SI unit of a keyword for a task, as a short string.

    Examples
    --------
    >>> parameter_unit("force", "rcm"), parameter_unit("human_gain", "path")
    ('N m', 'N/m')

    A fixture takes its family's (rotation: the cone's; translation: the path's).
    """
    from models.fixtures.registry import task_family

    rot = task_family(task) == "rcm"
    units = {
        "k_d": "1", "c_tau": "1", "servo_period": "s", "servo_delay": "s",
        "sensor_period": "s", "sensor_latency": "s", "human_delay": "s",
        "force": "N m" if rot else "N",
        "human_gain": "N m/rad" if rot else "N/m",
        "c": "rad/(N m s)" if rot else "m/(N s)",
        "error_scale": "1/rad" if rot else "1/m",
        "arm_mass": "kg", "arm_damping": "N s/m", "arm_stiffness": "N/m",
        "lever_arm": "m", "force_filter_hz": "Hz", "velocity_bandwidth_hz": "Hz",
        "virtual_mass": "kg m^2" if rot else "kg",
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
    n = _check_count(n, f"{argname}: n", minimum=2, maximum=MAX_AXIS_CELLS)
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
    if name == "sensor_period":
        ticks = _whole_ticks(name, lo, hi, n, params["servo_period"])
        ticks = ticks[ticks >= 1]
        if ticks.size == 0:
            raise ValueError(f"sensor_period range [{lo:g}, {hi:g}] s holds no "
                             f"whole multiple >= 1 of {params['servo_period']:g} s")
        return ticks * params["servo_period"]
    return np.linspace(lo, hi, n)


def _at_axis_value(p, name, value, st0):
    """Set one scalar axis value in the keywords ``p`` (in place).

    ``servo_period`` keeps every delay in ticks, ``sensor_period`` keeps the
    latency in frames (``st0``: the tick counts of the fixed timing).
    """
    if name == "servo_period":
        p.update(_timing_at_period(float(value), st0))
    elif name == "sensor_period":
        p["sensor_period"] = float(value)
        p["sensor_latency"] = st0.latency_frames * float(value)
    elif name in ("force_filter_hz", "velocity_bandwidth_hz") and \
            math.isinf(value):
        p.pop(name, None)  # an infinite cut-off: the element is off
    else:
        p[name] = float(value)
    return p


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
    paper_point_spectral_radius : float
        Spectral radius of the design at ``paper_point`` with the map's fixed
        keywords (>= 1: the design is unstable).
    paper_point_in_map : bool
        True when ``paper_point`` lies inside the map's axis ranges.
    boundary_closed : tuple of tuple of (bool, bool)
        For each ``x`` value, whether each piece of :attr:`boundary`
        includes its ends (:attr:`analysis.stability.StableSet.closed`: only
        an admissible, stable end of the range, e.g. ``k_d = 0`` on the path
        with the operator, ``[0, hi)``); empty when not computed.
    y_spacing : {"linear", "logit"}
        How the ``y`` values are spaced (``"logit"``: uniform in
        ``ln(k_d / (1 - k_d)) = ln g``, for a ``k_d`` axis whose boundary is
        near 1).
    box : dict or None
        An operator box ``{name: (lo, hi)}`` (:mod:`analysis.boxmap`): the
        cells and the boundary are then for every operator in it.
    certified : bool or None
        Over a box: the boundary is certified at every column (the Edge
        Theorem) and so every stable cell is proved stable for the whole
        box; False otherwise (sampled operators).  None for a point map.
    box_note : str
        Over a box: what the cells and the boundary are and what is proved.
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
    paper_point_spectral_radius: float = math.nan
    paper_point_in_map: bool = True
    boundary_closed: tuple = ()
    y_spacing: str = "linear"
    box: dict | None = None
    certified: bool | None = None
    box_note: str = ""

    def __reduce__(self):
        # picklable (a worker process returns it; scripts/gain_map.py): the
        # mapping proxy travels as a dict, the arrays come back read-only
        state = {k: (dict(v) if isinstance(v, MappingProxyType) else v)
                 for k, v in self.__dict__.items()}
        return (_unpickle_gain_map, (state,))

    @property
    def shape(self):
        """``(ny, nx)``."""
        return self.stable.shape

    @property
    def off_design(self):
        """The fixed keywords whose values differ from the paper's design
        (``{name: value}``; no arm, lever arm 0.1 m): when not empty, the
        paper's point on the map is not the paper's design."""
        paper = dict(paper_design(self.task, self.user), arm_mass=0.0, arm_damping=0.0,
                     arm_stiffness=0.0, lever_arm=0.1)
        out = {}
        for k, v in self.fixed.items():
            p = paper.get(k, 0.0)
            if isinstance(v, str) or isinstance(p, str):
                if v != p:
                    out[k] = v
            elif not math.isclose(float(v), float(p), rel_tol=1e-12, abs_tol=1e-15):
                out[k] = v
        for k, (lo, hi) in (self.box or {}).items():  # an operator box
            out[k] = f"{lo:g}:{hi:g}"
        return out

    @property
    def paper_point_stable(self):
        """True when the design at ``paper_point`` is stable."""
        return bool(self.paper_point_spectral_radius < 1.0)

    def paper_point_warning(self):
        """One line on an unstable or off-map design point, else None."""
        px, py = self.paper_point

        def unit(u):
            return "" if u == "1" else f" {u}"

        where = (f"({self.x_name} = {px:g}{unit(self.x_unit)}, "
                 f"{self.y_name} = {py:g}{unit(self.y_unit)})")
        parts = []
        if not self.paper_point_stable:
            parts.append(f"the design point {where} is UNSTABLE (spectral radius "
                         f"{self.paper_point_spectral_radius:.4g})")
        if not self.paper_point_in_map:
            parts.append(f"the design point {where} lies outside the map")
        return "; ".join(parts) or None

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
            "boundary": [dict({"x": float(xv),
                               "pieces": [[float(a), float(b)] for a, b in pcs]},
                              **({"closed": [list(c) for c in self.boundary_closed[i]]}
                                 if i < len(self.boundary_closed) else {}))
                         for i, (xv, pcs) in enumerate(self.boundary)],
            "boundary_method": self.boundary_method,
            "fixed": {k: (v if isinstance(v, str) else float(v))
                      for k, v in self.fixed.items()},
            "paper_point": [float(v) for v in self.paper_point],
            "paper_point_stable": self.paper_point_stable,
            "paper_point_spectral_radius": float(self.paper_point_spectral_radius),
            "paper_point_in_map": bool(self.paper_point_in_map),
            **({} if self.box is None else {
                "box": {k: [float(lo), float(hi)] for k, (lo, hi) in self.box.items()},
                "certified": bool(self.certified), "box_note": self.box_note}),
        }

    def csv_text(self):
        """CSV of every cell: x, y, stable, spectral radius, convergence time."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([f"{self.x_name} [{self.x_unit}]", f"{self.y_name} [{self.y_unit}]",
                    "stable", "spectral_radius", "convergence_time_s"])
        X, Y = np.meshgrid(self.x, self.y)
        t = np.asarray(self.convergence_time_s, dtype=float).ravel()
        t = np.where(np.isinf(t), np.inf, t)  # written "inf"

        def column(a):  # repr of every float, formatted in C by the list's repr
            text = repr(np.asarray(a, dtype=float).ravel().tolist())[1:-1]
            return text.split(", ") if text else []

        cols = [column(X), column(Y),
                ["1" if s else "0" for s in self.stable.ravel().tolist()],
                column(self.spectral_radius), column(t)]
        body = "\n".join(",".join(row) for row in zip(*cols))
        return buf.getvalue() + (body + "\n" if body else "")


def _unpickle_gain_map(state):
    state = {k: (_readonly(v) if isinstance(v, np.ndarray) else v)
             for k, v in state.items()}
    state["fixed"] = MappingProxyType(state["fixed"])
    return GainMap(**state)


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
        # k_d = 0 does not depend on the force (a = 0): its closedness carries over
        closed = tuple(tuple(ref.to_dict()["closed"]) for _ in xs)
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
        closed = tuple(tuple((False, False) for _ in pcs) for _, pcs in cols)
        how = f"stable force set at k_d {k0:g}"
    method = (f"{ref.method} (tolerance {ref.tolerance:g}) of the {how} "
              f"(analysis.stability), mapped exactly to every column: the plant "
              f"depends on force and k_d only through a = c (1 - c_tau) F s "
              f"k_d/(1 - k_d) (checked)")
    return tuple(cols), method, closed


#: x axes whose k_d boundary :func:`analysis.stability.stable_kd_intervals_batch`
#: computes for all columns at once (its array keywords).
_BATCH_X = ("c", "c_tau", "force", "human_gain", "error_scale")


def _cells_disagree(pieces, closed, ys, rho_col, tol):
    """True when a cell of one column, farther than ``2 tol`` from every
    piece end, is stable (``rho < 1``) outside the pieces or unstable inside."""
    inside = np.zeros(ys.size, dtype=bool)
    near = np.zeros(ys.size, dtype=bool)
    for (lo, hi), (c_lo, c_hi) in zip(pieces, closed):
        inside |= (((ys > lo) | (c_lo & (ys == lo)))
                   & ((ys < hi) | (c_hi & (ys == hi))))
        near |= (np.abs(ys - lo) <= 2 * tol) | (np.abs(ys - hi) <= 2 * tol)
    stable = rho_col < 1.0
    return bool(np.any((inside != stable) & ~near & np.isfinite(rho_col)))


def _boundary_batch(task, user, x_name, xs, ys, params, rho):
    """Stable k_d pieces of every column by one batched D-decomposition.

    :func:`analysis.stability.stable_kd_intervals_batch` over the x values
    (its per-point checks; a point failing one is redone by
    :func:`analysis.stability.stable_kd_intervals`).  Defence in depth, in
    place of the one-by-one route's seven-point spot check: every column's
    pieces are compared with the map's own cells (``rho``, shape ``(ny,
    nx)``), and a column where a cell farther than 2e-9 from every end
    disagrees is redone one by one, so a column is either batched and
    consistent with its 200 cells or the one-by-one result.
    """
    from analysis import stability

    p = {k: v for k, v in params.items() if k not in (x_name, "k_d")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stability.StabilityWarning)
        b = stability.stable_kd_intervals_batch(task, user,
                                                **{x_name: np.asarray(xs, float)}, **p)
    out, closed = [], []
    n_redo, n_uncert = 0, 0
    for j, xv in enumerate(xs):
        pieces = tuple((float(lo), float(hi)) for lo, hi in b.intervals[j])
        ends = tuple((bool(lo == 0.0 and b.closed_at_zero[j]), False) for lo, _ in pieces)
        ok = bool(b.certified[j])
        if _cells_disagree(pieces, ends, ys, rho[:, j], b.tolerance):
            n_redo += 1
            q = dict(p)
            q[x_name] = float(xv)
            res = stability.stable_kd_intervals(task, user, **q)
            pieces, ends = _pieces_over(res, float(ys[-1]))
            ok = bool(res.certified)
        n_uncert += not ok
        out.append((float(xv), pieces))
        closed.append(ends)
    method = (f"{b.method} (tolerance {b.tolerance:g}"
              + (f", NOT certified at {n_uncert} of {len(xs)} columns" if n_uncert else "")
              + f"), analysis.stability, batched over the {len(xs)} columns "
              f"(stable_kd_intervals_batch; {b.n_fallback} redone one by one by its "
              f"checks, {n_redo} because a cell disagreed)")
    return tuple(out), method, tuple(closed)


def _boundary(task, user, x_name, y_name, xs, ys, params, rho=None):
    """Exact stable pieces in ``y`` at every ``x``; (tuple, method str).

    ``rho`` (the map's cells, shape ``(ny, nx)``) enables the batched k_d
    route (:func:`_boundary_batch`) for the x axes in :data:`_BATCH_X`.
    """
    from analysis import robust, stability

    if y_name not in _BOUNDARY_AXES:
        return (), (f"not available: analysis.stability does not scan {y_name}"
                    + (" (delays held in whole ticks)" if y_name == "servo_period"
                       else "")), ()
    if {x_name, y_name} == {"force", "k_d"} and _through_loop_gain(task, user, params):
        return _boundary_fast(task, user, x_name, y_name, xs, params)
    from .coupled import is_coupled

    if (y_name == "k_d" and x_name in _BATCH_X and rho is not None
            and not robust.is_box(params) and not is_coupled(task, user)):
        return _boundary_batch(task, user, x_name, xs, ys, params, rho)
    st0 = _timing_counts(params)
    out, method, closed = [], "", []
    for xv in xs:
        p = dict(params)
        p.pop(y_name, None)
        _at_axis_value(p, x_name, xv, st0)
        if y_name == "k_d":
            res = stability.stable_kd_intervals(task, user, **p)
        elif y_name in ("servo_delay", "sensor_latency", "human_delay"):
            res = stability.stable_intervals(y_name, task, user,
                                             bounds=(float(ys[0]), float(ys[-1])), **p)
        else:
            res = stability.stable_intervals(y_name, task, user, **p)
            if res.searched is not None and res.period is None and ys[-1] > res.searched[1]:
                # a finite searched range below the map's top: search the map's range
                res = stability.stable_intervals(
                    y_name, task, user, bounds=(res.searched[0], float(ys[-1])), **p)
        pieces, ends = _pieces_over(res, float(ys[-1]))
        out.append((float(xv), pieces))
        closed.append(ends)
        method = (f"{res.method} (tolerance {res.tolerance:g}"
                  + ("" if res.certified else ", NOT certified") + "), analysis.stability")
    if y_name in ("servo_delay", "sensor_latency", "human_delay"):
        method += "; pieces are closed runs [first, last] of stable whole-step values"
    return tuple(out), method, tuple(closed)


def _pieces_over(res, top):
    """Pieces of a :class:`analysis.stability.StableSet` with their closed ends;
    a periodic set is repeated up to ``top`` (at least one period)."""
    pieces = [(float(a), float(b)) for a, b in res.intervals]
    ends = [tuple(c) for c in res.to_dict()["closed"]]
    if res.period is not None and pieces:
        lo0, hi0 = res.searched
        k = 1
        while lo0 + k * res.period < top:
            for (a, b), c in zip(res.intervals, res.to_dict()["closed"]):
                a2, b2 = a + k * res.period, b + k * res.period
                if pieces[-1][1] == a2 and a2 != lo0 + k * res.period:
                    pieces[-1] = (pieces[-1][0], b2)
                else:
                    pieces.append((a2, b2))
                    ends.append((False, False))
            k += 1
    return tuple(pieces), tuple(ends)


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
        with _prof.stage("paper point", 1):  # its spectral radius, by eigenvalues
            paper_rho = float(_spectral_radius(task, user, method="eigvals",
                                               **pp)[0])
    except ValueError:  # e.g. a paper value off the whole-tick grid
        paper_rho = math.nan

    rho = np.empty((ny, nx))
    step = np.empty((ny, nx))
    notes, n_fallback = set(), 0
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
        bnd, bmethod, bclosed = _boundary(task, user, x[0], y[0], xs, ys, params, rho)
    else:
        bnd, bmethod, bclosed = (), "not computed", ()
    fixed_out = {k: v for k, v in params.items() if k not in names}
    method_note = (
        "spectral radius: " + " + ".join(sorted(notes))
        + f" ({n_fallback} of {nx * ny} cells fell back to eigenvalues; chunks of <= "
        f"{chunk_cells} cells); stable iff rho < 1; t100 = step ln(100) / -ln(rho)"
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
        stable=_readonly(rho < 1.0), spectral_radius=_readonly(rho),
        convergence_time_s=_readonly(convergence_time(rho, step)),
        step_s=_readonly(step), boundary=bnd, boundary_method=bmethod,
        boundary_closed=bclosed,
        fixed=MappingProxyType(fixed_out), paper_point=paper_point, method=method_note,
        paper_point_spectral_radius=paper_rho, paper_point_in_map=in_map,
        y_spacing=y_spacing,
    )
