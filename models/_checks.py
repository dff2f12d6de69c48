"""Input validation shared by the numeric law, the plants and the simulator.

One place for the range, integer, flag and array checks, so that every
boundary of the package words its errors the same way: ``ValueError:
c_tau=1.3 is outside [0, 1]``.  Strings, bytes, ``None``, booleans and
complex numbers are never read as real numbers (``c="0.004"`` is an error,
not 0.004), and every message names the argument.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["check_range", "check_time", "check_int", "check_flag",
           "check_callback", "real_array", "broadcast_shapes_named",
           "whole_multiple", "WHOLE_RTOL", "WHOLE_ATOL_MAX", "MAX_DELAY_TICKS"]

#: Longest delay line of a model, in servo ticks (and the most servo ticks
#: per sensor frame).  A human's visuomotor delay is 0.1-0.3 s (the paper's
#: model: 0.15 s), a cooperative robot's servo runs at 100 Hz-1 kHz (the
#: paper's: 300 Hz) and a camera's latency is a few frames: 0.5 s of delay at
#: 1 kHz (500 ticks) plus 0.1 s of latency is beyond every real design.  The
#: linear model's order is bounded by it (:data:`symbolic.timing.MAX_LOOP_ORDER`,
#: where the work grows as the cube of the order) and so is the simulator's
#: delay line (``human_delay=1e6`` would be 3e8 ticks, 2.4 GB a member).
MAX_DELAY_TICKS = 600

#: Relative tolerance of the whole-tick / whole-frame checks (``(1/30) /
#: (1/300)`` is ``10.000000000000002`` in floating point), capped at
#: :data:`WHOLE_ATOL_MAX` ticks: uncapped, a relative tolerance accepts any
#: huge delay (``1e6 s / (1/300 s)`` would be within ``1e-9 * 3e8 = 0.3``
#: tick of anything).
WHOLE_RTOL = 1e-9

#: Largest tolerance of the whole-tick checks, in ticks (frames): the
#: relative tolerance reaches it at 1000 ticks.  4 ulp of the ratio are
#: added for the rounding of the division.
WHOLE_ATOL_MAX = 1e-6

_EPS = float(np.finfo(float).eps)


def _not_real(value):
    """True for inputs that numpy would coerce but that are not real numbers:
    str, bytes, None, booleans, complex, and arrays of those (object dtype)."""
    if value is None or isinstance(value, (str, bytes, bool, np.bool_, complex,
                                           np.complexfloating)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype.kind not in "iuf"
    return False


def real_array(value, name, *, unit=""):
    """``value`` as a float array; refuse what is not an array of reals.

    Parameters
    ----------
    value : array_like
        Real numbers (any shape).  Strings, bytes, ``None``, booleans,
        complex numbers, and sequences holding any of them are refused.
    name : str
        Argument name used in the message.
    unit : str, optional
        Unit named in the message.

    Returns
    -------
    ndarray of float

    Raises
    ------
    ValueError
        Naming the argument and what it got.

    Examples
    --------
    >>> real_array([1, 2.5], "f")
    array([1. , 2.5])
    >>> real_array("0.004", "c")
    Traceback (most recent call last):
    ...
    ValueError: c='0.004' must be a real number or array of real numbers, got str
    """
    if type(value) is np.ndarray and value.dtype.kind in "iuf":  # the common case
        return value.astype(float, copy=False)

    def msg():  # formed only for a refusal (the repr of an array costs ~60 us)
        unit_s = f" ({unit})" if unit else ""
        what = f"{name}={value!r}" if not isinstance(value, np.ndarray) or value.size <= 6 \
            else f"{name} (array of shape {value.shape})"
        return f"{what} must be a real number or array of real numbers{unit_s}, got "

    if _not_real(value):
        kind = type(value).__name__ if not isinstance(value, np.ndarray) \
            else f"an array of dtype {value.dtype}"
        raise ValueError(msg() + kind)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged sequences
        raise ValueError(msg() + f"{type(value).__name__} ({exc})") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(msg() + f"{type(value).__name__} of {raw.dtype.kind!r}-kind "
                                 f"entries (dtype {raw.dtype})")
    return raw.astype(float, copy=False)


def broadcast_shapes_named(**shapes):
    """The broadcast shape of named shapes; the error names them all.

    Parameters
    ----------
    **shapes : tuple of int
        Argument name -> its (batch) shape.

    Examples
    --------
    >>> broadcast_shapes_named(f=(3,), c=(1,))
    (3,)
    >>> broadcast_shapes_named(f=(3,), c=(4,))
    Traceback (most recent call last):
    ...
    ValueError: batch shapes do not broadcast: f (3,), c (4,)
    """
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        listed = ", ".join(f"{k} {tuple(s)}" for k, s in shapes.items())
        raise ValueError(f"batch shapes do not broadcast: {listed}") from None


def check_int(value, name, lo, hi=None, *, hint=""):
    """``value`` as an ``int`` after checking it is an integer in ``[lo, hi]``.

    Integral floats (``400.0``, as a TOML or JSON reader gives them) are
    accepted; ``2.5``, booleans, strings and arrays are not.

    Examples
    --------
    >>> check_int(400, "n", 2, 10**6)
    400
    >>> check_int(2.5, "n", 2, 10**6)
    Traceback (most recent call last):
    ...
    ValueError: n=2.5 must be an integer in [2, 1000000]
    """
    rng = f"[{lo}, inf)" if hi is None else f"[{lo}, {hi}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}={value!r} must be an integer in {rng}{hint}")
    if isinstance(value, numbers.Integral):
        v = int(value)
    else:
        f = float(value)
        if not (math.isfinite(f) and f.is_integer()):
            raise ValueError(f"{name}={value!r} must be an integer in {rng}{hint}")
        v = int(f)
    if v < lo or (hi is not None and v > hi):
        # an integral float as given (1e+300, not its 301-digit integer)
        shown = v if isinstance(value, numbers.Integral) else float(value)
        raise ValueError(f"{name}={shown!r} is outside {rng}{hint}")
    return v


def check_flag(value, name):
    """``value`` if it is a bool (``True``/``False``), else a ValueError.

    >>> check_flag("yes", "progress")
    Traceback (most recent call last):
    ...
    ValueError: progress='yes' must be True or False
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r} must be True or False")
    return bool(value)


def check_callback(value, name, *, flag=True):
    """``None``, a bool (if ``flag``) or a callable; anything else is refused.

    >>> check_callback("yes", "progress")
    Traceback (most recent call last):
    ...
    ValueError: progress='yes' must be None, True, False or a callable
    """
    if value is None or callable(value) or (flag and isinstance(value, (bool, np.bool_))):
        return value
    allowed = "None, True, False or a callable" if flag else "None or a callable"
    raise ValueError(f"{name}={value!r} must be {allowed}")


def _float_in_range(v, lo, hi, lo_open, hi_open):
    """True when the float ``v`` passes :func:`check_range`'s tests: finite
    (``v - v`` is 0 only then) and inside the bounds, compared as numpy
    compares a float64 with a Python bound (the bound taken as a float64).
    False sends it to the general path (which then refuses it or, for a
    bound that is neither None nor a real, does what it does)."""
    if not v - v == 0.0:
        return False
    try:
        if lo is not None:
            lo = float(lo)
            if not (v > lo if lo_open else v >= lo):
                return False
        if hi is not None:
            hi = float(hi)
            if not (v < hi if hi_open else v <= hi):
                return False
    except (TypeError, ValueError, OverflowError):
        return False
    return True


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
        interval; booleans, strings, bytes, ``None``, complex and non-finite
        values are rejected.

    Examples
    --------
    >>> check_range([0.2, 0.5], "c_tau", 0.0, 1.0, lo_open=False, hi_open=False)
    array([0.2, 0.5])
    >>> check_range(1.3, "c_tau", 0.0, 1.0, lo_open=False, hi_open=False)
    Traceback (most recent call last):
    ...
    ValueError: c_tau=1.3 is outside [0, 1]
    """
    if type(value) is float and _float_in_range(value, lo, hi, lo_open, hi_open):
        # the common case (a Python float inside the range): the comparisons
        # below on one float64, without the array passes (6.7 -> 0.6 us)
        return np.array(value)
    if _not_real(value):
        raise ValueError(f"{name}={value!r} must be a real number")
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iuf":
            raise TypeError(raw.dtype)
        arr = raw.astype(float, copy=False)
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
    if _not_real(value) and not isinstance(value, np.ndarray):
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


def whole_multiple(value, unit, *, name, unit_name, minimum=0, maximum=None,
                   why=""):
    """Number of whole ``unit`` periods in ``value`` (relative tol 1e-9).

    Parameters
    ----------
    value, unit : float
        Durations (s), ``unit > 0``.
    name, unit_name : str
        Argument names for the error message.
    minimum : int
        Smallest allowed count.
    maximum : int, optional
        Largest allowed count (None: no bound).
    why : str, optional
        Why there is a maximum (appended to its message).

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If ``value / unit`` is not within :data:`WHOLE_RTOL` (relative, at
        most :data:`WHOLE_ATOL_MAX` ticks, plus 4 ulp of the ratio) of an
        integer in ``[minimum, maximum]``; the message names both
        arguments, their values, the ratio and the allowed counts.

    Examples
    --------
    >>> whole_multiple(1 / 30, 1 / 300, name="sensor_period",
    ...                unit_name="servo_period")
    10
    >>> whole_multiple(1e6 + 1e-3, 1 / 300, name="human_delay",
    ...                unit_name="servo_period")
    Traceback (most recent call last):
    ...
    ValueError: human_delay=1e+06 s is not a whole multiple of servo_period=0.00333333 s (ratio 300000000.3; allowed: 0, 1, 2, ... times servo_period, relative tolerance 1e-09, at most 1e-06 tick)
    """
    ratio = value / unit
    if not math.isfinite(ratio):
        raise ValueError(
            f"{name}={value:g} s / {unit_name}={unit:g} s is not finite"
        )
    k = round(ratio)
    tol = min(WHOLE_RTOL * max(1.0, abs(ratio)), WHOLE_ATOL_MAX) + 4 * _EPS * abs(ratio)
    if abs(ratio - k) > tol or k < minimum:
        allowed = ", ".join(str(minimum + i) for i in range(3))
        raise ValueError(
            f"{name}={value:g} s is not a whole multiple of {unit_name}={unit:g} s "
            f"(ratio {ratio:.12g}; allowed: {allowed}, ... times {unit_name}, "
            f"relative tolerance {WHOLE_RTOL:g}, at most {WHOLE_ATOL_MAX:g} tick)"
        )
    if maximum is not None and k > maximum:
        raise ValueError(
            f"{name}={value:g} s is {k if k < 10**15 else f'{ratio:.6g}'} times "
            f"{unit_name}={unit:g} s (allowed: "
            f"at most {maximum}{why})"
        )
    return int(k)
