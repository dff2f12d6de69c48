"""Input validation shared by the numeric law, the plants and the simulator.

One place for the range check, so that every boundary of the package words
its errors the same way: ``ValueError: c_tau=1.3 is outside [0, 1]``.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["check_range", "check_time", "whole_multiple", "WHOLE_RTOL"]

#: Relative tolerance of the whole-tick / whole-frame checks
#: (``(1/30) / (1/300)`` is ``10.000000000000002`` in floating point).
WHOLE_RTOL = 1e-9


def check_range(value, name, lo, hi, *, lo_open, hi_open, unit="", hint=""):
    """Return ``value`` as a float array after checking it lies in a range.

    Parameters
    ----------
    value : float or array_like
        Scalar or array parameter (any shape).
    name : str
        Argument name used in the message.
    lo, hi : float or None
        Bounds (None: unbounded on that side).
    lo_open, hi_open : bool
        Whether each bound is excluded.
    unit : str, optional
        Unit appended to the interval in the message.
    hint : str, optional
        Text appended to the message (for example what to do instead).

    Raises
    ------
    ValueError
        Naming the argument, its first offending value and the allowed
        interval; booleans, non-numbers and non-finite values are rejected.

    Examples
    --------
    >>> check_range([0.2, 0.5], "c_tau", 0.0, 1.0, lo_open=False, hi_open=False)
    array([0.2, 0.5])
    >>> check_range(1.3, "c_tau", 0.0, 1.0, lo_open=False, hi_open=False)
    Traceback (most recent call last):
    ...
    ValueError: c_tau=1.3 is outside [0, 1]
    """
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r} must be a real number")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}={value!r} must be a real number") from exc
    bad = ~np.isfinite(arr)
    if lo is not None:
        bad |= (arr <= lo) if lo_open else (arr < lo)
    if hi is not None:
        bad |= (arr >= hi) if hi_open else (arr > hi)
    if np.any(bad):
        v = arr[tuple(np.argwhere(bad)[0])] if arr.ndim else arr[()]
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        unit_s = f" {unit}" if unit else ""
        raise ValueError(
            f"{name}={float(v):g} is outside {left}{lo_s}, {hi_s}{right}"
            f"{unit_s}{hint}"
        )
    return arr


def _sp(unit):
    return f" {unit}" if unit else ""


def _paren(unit):
    return f" ({unit})" if unit else ""


def check_time(value, name, *, positive, unit="s"):
    """Validate a scalar duration in seconds and return it as a float.

    Parameters
    ----------
    value : float
        Duration (s); a 0-d array is accepted, a longer array is not (timing
        keywords fix the model structure).
    name : str
        Argument name used in the message.
    positive : bool
        ``(0, inf)`` if true, else ``[0, inf)``.
    unit : str, optional
        Unit named in messages (default ``"s"``; other non-negative scalars
        such as a noise level in m or rad use the same check).

    Examples
    --------
    >>> check_time(0.15, "human_delay", positive=False)
    0.15
    >>> check_time(0.0, "servo_period", positive=True)
    Traceback (most recent call last):
    ...
    ValueError: servo_period=0 is outside (0, inf) s
    """
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r} must be a real number"
                         + (" of seconds" if unit == "s" else _paren(unit)))
    if not isinstance(value, numbers.Real):
        arr = np.asarray(value) if not isinstance(value, str) else None
        if arr is None or arr.ndim != 0 or not np.issubdtype(arr.dtype, np.number):
            raise ValueError(
                f"{name}={value!r} must be a real scalar{_paren(unit)}: the timing "
                f"keywords fix the model structure and cannot be arrays"
            )
        value = arr[()]
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}={v!r} must be finite{_paren(unit)}")
    if positive and v <= 0:
        raise ValueError(f"{name}={v:g} is outside (0, inf){_sp(unit)}")
    if not positive and v < 0:
        raise ValueError(f"{name}={v:g} is outside [0, inf){_sp(unit)}")
    return v


def whole_multiple(value, unit, *, name, unit_name, minimum=0):
    """Number of whole ``unit`` periods in ``value`` (relative tol 1e-9).

    Parameters
    ----------
    value, unit : float
        Durations (s), ``unit > 0``.
    name, unit_name : str
        Argument names for the error message.
    minimum : int
        Smallest allowed count.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If ``value / unit`` is not within ``1e-9`` (relative) of an integer
        ``>= minimum``; the message names both arguments, their values, the
        ratio and the allowed counts.

    Examples
    --------
    >>> whole_multiple(1 / 30, 1 / 300, name="sensor_period",
    ...                unit_name="servo_period")
    10
    """
    ratio = value / unit
    k = round(ratio)
    if abs(ratio - k) > WHOLE_RTOL * max(1.0, abs(ratio)) or k < minimum:
        allowed = ", ".join(str(minimum + i) for i in range(3))
        raise ValueError(
            f"{name}={value:g} s is not a whole multiple of {unit_name}={unit:g} s "
            f"(ratio {ratio:.12g}; allowed: {allowed}, ... times {unit_name}, "
            f"relative tolerance {WHOLE_RTOL:g})"
        )
    return int(k)
