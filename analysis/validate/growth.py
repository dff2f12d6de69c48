"""The growth criterion: does a run's error envelope grow or decay?

:func:`classify_growth` and its verdict :class:`GrowthEstimate` (section
"Growth criterion" of :mod:`analysis.validate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GrowthEstimate", "classify_growth"]


@dataclass(frozen=True)
class GrowthEstimate:
    """Verdict of the growth criterion for a batch of runs.

    Attributes
    ----------
    rate : ndarray
        Least-squares slope of ``ln`` of the windowed RMS envelope over the
        measured part (per sample); nan where the envelope left the range.
    unstable : ndarray of bool
        The verdict (see the module docstring).
    in_range : ndarray of bool
        The envelope stayed within ``[floor, ceiling] * |e0|`` and the run
        did not diverge: ``rate`` is a linear-regime measurement.
    reason : ndarray of str
        ``"diverged"``, ``"ceiling"``, ``"floor"`` or ``"rate"``.
    """

    rate: np.ndarray
    unstable: np.ndarray
    in_range: np.ndarray
    reason: np.ndarray


def classify_growth(errors, *, initial_error, settle, window, floor=1e-4,
                    ceiling=1e2, diverged=None):
    """Classify runs as growing or decaying from their error envelope.

    Parameters
    ----------
    errors : array_like, shape (n, ...)
        Error samples (any unit), time first, one sample per ``dt``.
    initial_error : float or array_like
        ``e0`` (same unit), broadcast with the batch axes ``...``; nonzero.
    settle : int
        Samples skipped before measuring (>= 0).
    window : int
        Samples per RMS window (>= 1); at least two windows must fit after
        ``settle``.
    floor, ceiling : float
        Envelope range relative to ``|e0|`` (0 < floor < 1 < ceiling).
    diverged : array_like of bool, optional
        The simulator's divergence flag (batch shape).

    Returns
    -------
    GrowthEstimate

    Raises
    ------
    ValueError
        For arguments out of range (named).

    Examples
    --------
    >>> import numpy as np
    >>> k = np.arange(400)[:, None]
    >>> e = 1e-6 * np.array([0.99, 1.0, 1.01]) ** k
    >>> g = classify_growth(e, initial_error=1e-6, settle=0, window=10)
    >>> g.unstable.tolist(), g.reason.tolist()
    ([False, False, True], ['rate', 'rate', 'rate'])
    """
    e = np.asarray(errors, dtype=float)
    if e.ndim < 1:
        raise ValueError(f"errors of shape {e.shape} must have a time axis")
    n = e.shape[0]
    for name, v, lo in (("settle", settle, 0), ("window", window, 1)):
        if isinstance(v, bool) or int(v) != v or v < lo:
            raise ValueError(f"{name}={v!r} must be an integer >= {lo}")
    settle, window = int(settle), int(window)
    n_w = (n - settle) // window
    if n_w < 2:
        raise ValueError(
            f"window={window} and settle={settle} leave {n_w} windows in {n} "
            f"samples (at least 2 are needed)")
    if not (0.0 < floor < 1.0):
        raise ValueError(f"floor={floor!r} is outside (0, 1)")
    if not (1.0 < ceiling < math.inf):
        raise ValueError(f"ceiling={ceiling!r} is outside (1, inf)")
    e0 = np.abs(np.broadcast_to(np.asarray(initial_error, dtype=float), e.shape[1:]))
    if np.any(~np.isfinite(e0)) or np.any(e0 == 0):
        raise ValueError("initial_error must be finite and nonzero")
    x = e / e0
    finite = np.all(np.isfinite(x), axis=0)
    x = np.where(np.isfinite(x), x, 0.0)
    peak = np.max(np.abs(x), axis=0)
    blocks = x[settle:settle + n_w * window].reshape((n_w, window) + x.shape[1:])
    # RMS of |x| <= peak <= ceiling: no overflow; tiny values: guarded log
    env = np.sqrt(np.mean(blocks * blocks, axis=1))
    low = np.min(env, axis=0)
    y = np.log(np.maximum(env, 1e-300))
    t = (np.arange(n_w) + 0.5) * window
    t = (t - t.mean()).reshape((n_w,) + (1,) * (y.ndim - 1))
    rate = np.sum(t * (y - y.mean(axis=0)), axis=0) / np.sum(t * t)
    div = np.zeros(e.shape[1:], bool) if diverged is None else \
        np.broadcast_to(np.asarray(diverged, dtype=bool), e.shape[1:])
    div = div | ~finite
    above = peak > ceiling
    below = low < floor
    in_range = ~(div | above | below)
    unstable = div | above | (in_range & (rate > 0))
    reason = np.where(div, "diverged", np.where(above, "ceiling",
                                                 np.where(below, "floor", "rate")))
    return GrowthEstimate(rate=np.where(in_range, rate, np.nan),
                          unstable=np.asarray(unstable), in_range=np.asarray(in_range),
                          reason=np.asarray(reason))
