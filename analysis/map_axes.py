"""A gain map's axes: the parameters a map can sweep, their domains and units,
and the grid of an axis (timing axes snapped to whole ticks).

Part of :mod:`analysis.gainmap` (its module docstring describes the axes, the
timing axes and the size limits); the names are re-exported there.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from models.params import ARM_KEYWORDS, CONTROLLER_KEYWORDS

from .spectral import _TIMING, _check_count

__all__ = ["AXES", "MAX_AXIS_CELLS", "MAX_CELLS", "convergence_time", "parameter_unit"]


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
    conv = (rho_b > 0) & (rho_b < 1)
    # every cell at once (no gathers), the others overwritten: the same
    # operations on the converging cells
    with np.errstate(all="ignore"):
        out = np.asarray(step_b * _LN100 / -np.log(rho_b))  # 0-d stays an array
    np.copyto(out, np.inf, where=~conv)
    out[rho_b == 0] = 0.0
    return out if out.ndim else out[()]


def _convergence_time_where(rho, step, stable):
    """``np.where(stable, convergence_time(rho, step), inf)``: the same values
    (``step ln(100) / -ln(rho)`` on the stable cells with ``0 < rho < 1``, 0
    at ``rho = 0``, inf elsewhere) in one array of ``rho``'s shape; ``step``
    an array broadcasting with it, or the one model step of every cell as a
    scalar (the product ``step ln(100)`` is then that scalar's, the same
    value as per cell)."""
    num = step * _LN100
    conv = (rho > 0) & (rho < 1)
    conv &= stable
    with np.errstate(all="ignore"):  # rho next to 1: t overflows to inf
        if 2 * np.count_nonzero(conv) < conv.size:
            # the converging cells' logarithms only (libm's log, one call an
            # element; numpy's masked loops cost more where most cells converge)
            out = np.full(rho.shape, np.inf)
            np.log(rho, out=out, where=conv)
            np.negative(out, out=out, where=conv)
            np.divide(num, out, out=out, where=conv)
        else:
            out = np.log(rho)
            np.negative(out, out=out)
            np.divide(num, out, out=out)
            np.copyto(out, np.inf, where=~conv)
    zero = rho == 0
    zero &= stable
    out[zero] = 0.0
    return out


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
