r"""Sustained oscillations in a recorded error (:func:`detect_oscillation`).

A linearised fixture loop that is unstable need not make the simulator
diverge: the law's normal velocity falls with the error (on a straight path,
perfect user, ``v_n = c (1 - c_tau) F g u / (1 + g^2 u^2)``, eqs. 8, 11 with
``u`` the measured error), so the growing mode is bounded and the run settles
into a limit cycle near the frequency where the linear loop crosses the unit
circle.  This module finds such a sustained oscillation in the recorded
error of a run, from the error alone (no model): whether it is a limit cycle
of an unstable design or an oscillation forced by tremor, noise or the path's
curvature is for the caller to say, with the linear analysis beside it
(:func:`analysis.check_run`).

Method
------
The window is the last half of the valid run (up to the end point or the
divergence).  The error there is fitted by least squares with a cubic (the
slow, curvature-forced part) plus a sinusoid at the dominant frequency of
the Hann-windowed spectrum of the cubic's residual (the spectral peak refined
by a bounded scalar search on the fit's residual), among frequencies with at
least ``min_cycles`` periods in the window.  The same fit on the window's
first and second halves gives the envelope ratio.  The oscillation is
*sustained* when its amplitude is above ``floor``, the envelope ratio lies
in ``[1 - sustain_rtol, 1 / (1 - sustain_rtol)]`` (neither decaying, a
stable transient, nor still growing, an instability not yet bounded), and it
explains at least ``min_share`` of the residual's variance (a sinusoid, not
noise or an irregular motion); the reason names the first test that fails.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["Oscillation", "detect_oscillation"]


@dataclass(frozen=True)
class Oscillation:
    """A sinusoid found in a recorded error (:func:`detect_oscillation`).

    Attributes
    ----------
    sustained : bool
        True when the oscillation is neither decaying nor growing over the
        window, explains at least ``min_share`` of the error's variance
        about its slow part, and is above the amplitude floor.
    amplitude : float
        Amplitude of the fitted sinusoid (the error's unit: m or rad).
    frequency_hz : float
        Its frequency (Hz); ``nan`` when no frequency could be fitted.
    cycles : float
        Periods in the window.
    share : float
        Fraction of the variance about the slow (cubic) part that the
        sinusoid explains, in [0, 1].
    envelope_ratio : float
        Amplitude on the window's second half over that on its first half
        (< 1 decays, > 1 grows).
    rms : float
        Rms of the error about its slow part over the window (error unit):
        the size of a bounded oscillation, sinusoidal or not.
    window_s : (float, float)
        The window (s): the last half of the valid run.
    reason : str
        Why the oscillation is (not) sustained.
    """

    sustained: bool
    amplitude: float
    frequency_hz: float
    cycles: float
    share: float
    envelope_ratio: float
    rms: float
    window_s: tuple
    reason: str

    def as_dict(self):
        """A JSON-friendly dict (floats, ``window_s`` a list)."""
        d = asdict(self)
        d["window_s"] = list(self.window_s)
        return d


def _fit(t, x, w):
    """Least squares ``x ~ cubic(t) + a cos(w t) + b sin(w t)``.

    Returns ``(amplitude, residual sum of squares, slow-part residual)``.
    """
    tc = (t - t.mean()) / max(np.ptp(t), 1e-300)
    poly = np.stack([np.ones_like(tc), tc, tc ** 2, tc ** 3], axis=1)
    slow, *_ = np.linalg.lstsq(poly, x, rcond=None)
    base = x - poly @ slow
    M = np.concatenate([poly, np.cos(w * t)[:, None], np.sin(w * t)[:, None]],
                       axis=1)
    coef, *_ = np.linalg.lstsq(M, x, rcond=None)
    res = x - M @ coef
    return float(math.hypot(coef[4], coef[5])), float(res @ res), base


def detect_oscillation(time, error, *, stop_time=None, min_cycles=8,
                       min_share=0.5, sustain_rtol=0.25, floor=1e-12):
    """Sustained oscillation in the last half of a recorded error.

    Parameters
    ----------
    time : array_like, shape (n,)
        Recording times (s), increasing, uniformly spaced.
    error : array_like, shape (n,)
        Signed error (m or rad).
    stop_time : float, optional
        End of the valid run (s; the end point or the divergence); default
        the last record.
    min_cycles : float
        Fewest periods in the window (> 0): slower components are the slow
        part (the sine path's curvature-forced error).
    min_share : float
        Least fraction of the variance about the slow part the sinusoid must
        explain, in (0, 1].
    sustain_rtol : float
        Allowed envelope change over the window, in (0, 1).
    floor : float
        Least amplitude of a sustained oscillation (error unit), >= 0.

    Returns
    -------
    Oscillation

    Raises
    ------
    ValueError
        For mismatched or non-finite arrays, or an option out of range.

    Examples
    --------
    A 5 Hz sinusoid of amplitude 0.1 on a slow drift, sampled at 30 Hz:

    >>> t = np.arange(0, 20, 1 / 30)
    >>> o = detect_oscillation(t, 0.1 * np.sin(2 * np.pi * 5 * t) + 0.01 * t)
    >>> o.sustained, round(o.amplitude, 6), round(o.frequency_hz, 6)
    (True, 0.1, 5.0)
    >>> detect_oscillation(t, np.exp(-t) * np.sin(2 * np.pi * 5 * t)).sustained
    False
    """
    t = np.asarray(time, dtype=float)
    e = np.asarray(error, dtype=float)
    if t.ndim != 1 or e.shape != t.shape:
        raise ValueError(f"time and error must be 1-D of one length "
                         f"(shapes {t.shape} and {e.shape})")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(e))):
        raise ValueError("time and error must be finite")
    if not (0.0 < float(min_cycles) < math.inf):
        raise ValueError(f"min_cycles={min_cycles!r} is outside (0, inf)")
    if not (0.0 < float(min_share) <= 1.0):
        raise ValueError(f"min_share={min_share!r} is outside (0, 1]")
    if not (0.0 < float(sustain_rtol) < 1.0):
        raise ValueError(f"sustain_rtol={sustain_rtol!r} is outside (0, 1)")
    if not (0.0 <= float(floor) < math.inf):
        raise ValueError(f"floor={floor!r} is outside [0, inf)")
    if t.size == 0:
        t = e = np.zeros(1)
    t_end = float(t[-1])
    if stop_time is not None and math.isfinite(stop_time):
        t_end = min(float(stop_time), t_end)
    keep = (t >= 0.5 * (t[0] + t_end)) & (t <= t_end + 1e-12)
    tw, x = t[keep], e[keep]
    window = (float(tw[0]), float(tw[-1]))
    rms = 0.0

    def none(reason, **kw):
        base = dict(sustained=False, amplitude=0.0, frequency_hz=math.nan,
                    cycles=0.0, share=0.0, envelope_ratio=math.nan,
                    rms=rms, window_s=window, reason=reason)
        base.update(kw)
        return Oscillation(**base)

    n = tw.size
    if n < 4 * max(int(math.ceil(min_cycles)), 4):
        return none(f"window too short ({n} records)")
    dt = float(np.median(np.diff(tw)))
    span = float(tw[-1] - tw[0]) + dt
    _, _, base = _fit(tw, x, 1.0)
    var = float(base @ base)
    rms = math.sqrt(var / n)
    if not var > 0.0:
        return none("no variation about the slow part")
    # spectral peak of the residual, at least min_cycles periods in the window
    spec = np.abs(np.fft.rfft(base * np.hanning(n))) ** 2
    freq = np.fft.rfftfreq(n, dt)
    ok = freq * span >= min_cycles
    if not np.any(ok[:-1]):
        return none("no frequency with enough periods in the window")
    k = int(np.flatnonzero(ok)[np.argmax(spec[ok])])
    f_lo = freq[max(k - 1, 1)]
    f_hi = freq[min(k + 1, freq.size - 1)]
    from scipy.optimize import minimize_scalar

    res = minimize_scalar(lambda f: _fit(tw, x, 2 * math.pi * f)[1],
                          bounds=(f_lo, f_hi), method="bounded",
                          options={"xatol": 1e-9 * max(f_hi, 1.0)})
    f = float(res.x)
    w = 2 * math.pi * f
    amp, rss, _ = _fit(tw, x, w)
    share = max(0.0, min(1.0, 1.0 - rss / var))
    half = n // 2
    a1 = _fit(tw[:half], x[:half], w)[0]
    a2 = _fit(tw[half:], x[half:], w)[0]
    ratio = a2 / a1 if a1 > 0 else math.inf
    cycles = f * span
    kw = dict(amplitude=amp, frequency_hz=f, cycles=cycles, share=share,
              envelope_ratio=ratio)
    if amp <= floor:
        return none(f"amplitude {amp:.3g} at or below the floor {floor:g}", **kw)
    if ratio < 1.0 - sustain_rtol:
        return none(f"decaying (envelope ratio {ratio:.3g} over the window)", **kw)
    if ratio > 1.0 / (1.0 - sustain_rtol):
        return none(f"still growing (envelope ratio {ratio:.3g} over the "
                    f"window)", **kw)
    if share < min_share:
        return none(f"the sinusoid explains {share:.2f} of the variance "
                    f"(< {min_share:g})", **kw)
    return Oscillation(sustained=True, window_s=window, rms=rms,
                       reason=f"{amp:.3g} at {f:.4g} Hz over {cycles:.1f} "
                              f"periods, envelope ratio {ratio:.3g}", **kw)
