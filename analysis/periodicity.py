r"""Does the simulator's run on the sine settle on its periodic orbit?

An independent check of :mod:`analysis.orbit_floquet` with the simulator
itself (:func:`models.simulate.simulate`, nothing of the Floquet model in
the decision).  The orbit of the sine path is ``S``-periodic: half a
wavelength later the error repeats with the opposite sign, ``e(t + P) =
-e(t)`` (``P`` the time the tool takes for half a wavelength).  A run that
starts on the curve (error 0: a large transient, the offset builds up)
converges to the orbit exactly when the orbit is stable; where it is
unstable the run does not (it diverges, or settles into a bounded
oscillation about the unstable orbit: a torus after a Neimark-Sacker
crossing).  The *deviation from periodicity*

.. math::

    D_j = e_{j + P} + e_j

(frame samples ``e_j``; ``P`` in frames, measured from the run's own
position along the path, not a whole number: ``e_{j + P}`` by a
band-limited fractional shift, a Kaiser-windowed sinc of 192 taps, ``beta =
28``, at the fixed fractional offset: below 1e-13 of the amplitude from 0 to
0.45 cycles a frame) therefore decays to zero on the stable side
and not on the unstable side.  Verdict per run: **converges** when the RMS
of ``D`` over the last window of ``ceil(P)`` frames is below ``decay`` (default
1e-3) times the RMS of the error itself there (the run is periodic to that
fraction of its own offset) and either the least-squares slope of ``ln
RMS D`` over the second half is below ``_FLAT_RATE`` = 2e-3 /s (flat or
decaying: the floor a converged run ends on, rounding on the paper's design
and 1e-4 to 8e-3 of the offset where the loop on the straight stretches is
above its straight-path boundary (below), flattens the slope to within
+-1e-3 /s) or the ratio is below
``decay^2``; otherwise **does not converge** (a bounded oscillation about
an unstable orbit keeps ``D`` of the size of the error; an orbit that
ceases to exist leaves a quasi-periodic motion with ``D`` at 0.1-0.5 of
the error, c_tau 0.6, 4 N, one frame of latency, 1 % past the last orbit).
Where the runs stay on a floor above ``decay`` below a sharp jump,
:func:`transition_verdict` brackets the jump instead (near periodic, below
1e-2 of the error, under it; left the orbit, at least 0.1, above it).

:func:`periodicity_bracket` runs every case at ``k_d (1 -/+ rel)`` around a
given boundary (the orbit's Floquet boundary): the simulator's boundary is
inside the bracket when the lower run converges and the upper one does not.
The horizon is planned from the Floquet exponent at the lower end (decay by
``e^{-ln decay} * 1.5``), capped at ``max_frames``; a lower run that has not
decayed by then is reported as undecided, never as agreeing.

**The section criterion** (:func:`section_deviation`, :func:`section_verdict`;
stated before it was computed on the grid, from case (e) below).  The
deviation ``D`` compares the run with itself ``P`` frames later through a
band-limited shift of the frame samples; where the sampled error is not
band-limited (the operator at c_tau 0.6, 4 N, 0.15 s, one frame, 1000 N/m:
a fast oscillation whose sidebands pass the frame rate's Nyquist limit) the
shift has a floor of its own that moves with the fractional part of ``P``:
1.6e-3 of the error at ``P`` = 157.06, 1.1e-2 at 157.43, 3.6e-4 to 2.4e-3 at
158.01, 1.9e-2 at 158.59 (frame-map runs of 24 000 frames, k_d 0.200 to
0.2102), while the same runs compared at equal position along the path are
S-symmetric to 1e-8 to 1e-5 of the error.  The section deviation is that
comparison: over the last half of the run, each frame's error ``e_j`` at the
closest point's ``x_j`` against the run's own error at ``x_j + lambda/2``,

.. math::

    \sigma = \mathrm{RMS}_j\,[E(x_j + \lambda/2) + e_j] / \mathrm{RMS}_j\, e_j,

``E`` the 4-point Lagrange interpolant of the same samples against ``x mod
lambda`` (samples closer than 1e-9 ``lambda`` merged: a periodic motion
revisits its points).  No frame shift and no band limit: on an S-symmetric
invariant curve (a graph over ``x``) ``sigma`` is the interpolation's floor
(measured at 0.95 of every row's reading of ``sine_periodicity.csv``,
12 000 frames: median 5e-9, largest 1.9e-4; the linear interpolant's
largest is 2.6e-2, so the cubic one is used).  Verdict
(:func:`section_verdict`): the lower run is on the S-symmetric motion when
``sigma < 1e-3`` (the decay of the 1e-3 criterion, not moved) and it did not
diverge; the upper run has left it by the existing test (``D`` at least 0.1
of the error, or diverged: there the shift's floor, at most 2e-2 measured,
does not decide).  The runs are those of :func:`periodicity_bracket` (the
simulator's start on the curve), at the longest horizon for every row.  No
level was fitted to a row.

**The tail criterion** (:func:`section_tail`, :func:`tail_state`,
:func:`tail_verdict`; stated before it was computed on the grid).  The
section criterion's "below" and "above" tests measure different things
(``sigma < 1e-3`` below, ``D >= 0.1`` above), and "not converged" is no
evidence of instability: a run near the boundary converges slowly.  The
tail criterion reads every run by one rule, the logical complement of
"converges to the S-symmetric motion", from ``sigma`` on the same runs:

1. **The tail's trend.**  The last half of the run is cut into ``n =
   min(16, floor((K/2) / ceil(2P)))`` equal windows (each at least a
   wavelength, ``2P`` frames), ``sigma_w`` is :func:`section_deviation`'s
   quantity within each window, and the least-squares slope of ``ln
   sigma_w`` against the windows' mid times is fitted with its standard
   error over all ``n`` windows (``rate``, ``se``) and over the last
   ``n // 2`` (``rate_q``, ``se_q``); ``n >= 8`` is needed, else no trend.
   *Decaying*: ``rate + 3 se < 0`` and ``rate_q + 3 se_q < 0`` (negative
   beyond three standard errors over the last half and over its second half:
   a run that still approaches its motion; the second test keeps a run that
   settles onto a torus from above, its decay dying out, from counting), and
   ``ln sigma`` falls by at least 0.1 over each fitted span on the line
   (``rate T/2 < -0.1`` and ``rate_q T/4 < -0.1``, ``T`` the run's
   duration: a flat tail whose slope is rounding is not decaying).
   *Growing*: ``rate - 3 se > 2e-3 /s`` and ``rate_q - 3 se_q > 2e-3 /s``
   (``_FLAT_RATE``, not moved).
2. **State of a run** (:func:`tail_state`): ``"left"`` if it diverged;
   else, with ``sigma`` the last half's (the section criterion's value):
   ``sigma < 1e-3`` and not growing: ``"on"`` (on the S-symmetric motion);
   ``sigma < 1e-3`` and growing: ``"undecided"`` (it is still near the
   motion but leaving it: no verdict either way); ``sigma >= 1e-3`` and
   decaying with ``D < 0.1``: ``"converging"``; decaying with ``D >= 0.1``:
   ``"undecided"`` (far from the motion and approaching something);
   ``sigma >= 1e-3`` and not decaying (the trend measured): ``"left"``;
   no trend or ``sigma`` nan: ``"undecided"``.
3. **Verdict** (:func:`tail_verdict`): the lower run is ``"on"`` or
   ``"converging"`` and the upper one ``"left"``; at a ``+1`` crossing
   (orbit-reading rows) a lower run off the primary orbit's half period
   does not count, and an upper run that is ``"on"`` or ``"converging"``
   with a half period off the primary orbit's by more than ``5e-4`` (the
   primary orbit's own where it is continued there, else the line through
   its half periods at the two lower runs' ``k_d``) has left the primary
   orbit.  An ``"undecided"`` run never agrees.

The levels are the existing ones (1e-3, 0.1, 2e-3 /s, 5e-4); the three
standard errors and the windows' count were fixed before the grid was run,
none fitted to a row.

The documented operator's push variation (three sinusoids, 0.1-1 Hz) makes
the loop aperiodic, so the operator runs here are the display operator with
constant push and no tremor (the orbit model's operator); the push
variation is checked by the twin runs of :mod:`analysis.validate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PeriodicityRun", "periodicity_deviation", "periodicity_bracket",
           "transition_verdict", "section_deviation", "section_verdict",
           "section_tail", "tail_state", "tail_verdict", "circle_convergence"]

#: Largest slope of ``ln RMS D`` (1/s) read as flat: a converged run's
#: deviation ends on a floor, 1e-4 to 8e-3 of the error at the large offsets
#: (c_tau 0.6, 4 N, 1-2 frames of latency: the orbit carries a 4-10 frame
#: oscillation on the straight stretches, and the motion is modulated by the
#: frame grid's phase against the curve; not the shift's error, which is
#: below 1e-13), where the measured slope is within +-1e-3 /s; an unstable orbit grows at its
#: Floquet exponent, 0.1-1 /s at 0.5 % above the boundary in the measured cases.
_FLAT_RATE = 2e-3

#: The transition reading (:func:`transition_verdict`): a run is *near
#: periodic* when its deviation is below ``_NEAR`` of its own error and flat
#: or decaying, and has *left* the orbit when the deviation is at least
#: ``_LEFT`` of its error (or it diverged).
_NEAR, _LEFT = 1e-2, 0.1

#: Keywords that fix the structure of a simulate call (scalars there).
_STRUCTURE = ("servo_period", "servo_delay", "sensor_period", "sensor_latency",
              "error_scale")


@dataclass(frozen=True)
class PeriodicityRun:
    """One run's verdict (see the module docstring).

    Attributes
    ----------
    k_d : float
    converges : bool
    half_period_frames : float
        ``P`` measured from the run.
    rms_first, rms_last : float
        Largest window RMS of ``D``, and the last one (m).
    rate : float
        Least-squares slope of ``ln RMS`` over the second half (1/s).
    frames : int
        Frames simulated.
    diverged : bool
    ratio : float
        ``rms_last`` over the RMS of the error in the last window (the
        deviation from periodicity relative to the run's own offset).
    section : float
        :func:`section_deviation` of the run (the deviation from S-symmetry
        at equal position along the path, over the last half; inf where
        the run diverged).
    tail : tuple of float
        :func:`section_tail` of the run: ``(rate, se, rate_q, se_q, n,
        span)`` (1/s, the window count, s; nan where the run diverged or
        has no trend).
    """

    k_d: float
    converges: bool
    half_period_frames: float
    rms_first: float
    rms_last: float
    rate: float
    frames: int
    diverged: bool
    ratio: float = math.nan
    section: float = math.nan
    tail: tuple = (math.nan, math.nan, math.nan, math.nan, 0, math.nan)


#: Half-width (taps a side) and Kaiser ``beta`` of the fractional shift.
_SHIFT_HALF, _SHIFT_BETA = 96, 28.0


def _shift_weights(frac, half=_SHIFT_HALF, beta=_SHIFT_BETA):
    """Weights of ``f(m + frac)`` from ``f(m - half + 1 ... m + half)``: a
    Kaiser-windowed sinc (band-limited interpolation).

    An order-8 Lagrange interpolant (the rule before) is exact on
    polynomials but its error grows like ``(omega h)^8 / 8!`` with the
    frequency: 6e-4 of the amplitude at 4.2 frames a cycle, the oscillation
    the orbit carries on the straight stretches at c_tau 0.6, 4 N, 1-2 frames
    of latency, which set the verdict's floor at 1e-4 to 6e-4 of the error
    there (measured); this shift's error is below 1e-13 of the amplitude
    for every frequency from 0.003 to 0.45 cycles a frame (sines of 0.003 ... 0.45
    cycles shifted by 0.1 ... 0.77 frames, against the closed form).
    """
    nodes = np.arange(-half + 1, half + 1)
    x = nodes - frac
    win = np.i0(beta * np.sqrt(np.clip(1.0 - (x / half) ** 2, 0.0, None))) / np.i0(beta)
    return nodes, np.sinc(x) * win


def periodicity_deviation(errors, along, wavelength, dt, *, decay=1e-3, with_ratio=False):
    """Verdict of one recorded run: ``(converges, P, rms_first, rms_last,
    rate)`` (module docstring), and ``ratio`` (``rms_last`` over the error's
    RMS in the last window) after them with ``with_ratio``.

    Parameters
    ----------
    errors, along : ndarray, shape (K,)
        The simulator's record at camera frames (m).
    wavelength : float
        Of the sine (m).
    dt : float
        Frame period (s).
    decay : float
        Required decay of the deviation.
    with_ratio : bool
    """
    nan = (False, math.nan, math.nan, math.nan, math.nan) + ((math.nan,) if with_ratio else ())
    e = np.asarray(errors, float)
    a = np.asarray(along, float)
    K = e.size
    if not np.all(np.isfinite(e)):
        return nan
    # P from the crossings of a = a_0 + w lambda/2 over the second half
    half = 0.5 * wavelength
    j0 = K // 2
    levels = np.arange(math.ceil(a[j0] / half), math.floor(a[-1] / half) + 1) * half
    idx = np.interp(levels, a, np.arange(K))
    if idx.size < 3:
        return nan
    P = float((idx[-1] - idx[0]) / (idx.size - 1))
    m = int(math.floor(P))
    nodes, w = _shift_weights(P - m)
    lo = -int(nodes[0])
    hi = K - m - int(nodes[-1])
    if hi - lo < 4 * P:
        return (False, P) + nan[2:]
    js = np.arange(lo, hi)
    shifted = sum(wk * e[js + m + int(nk)] for nk, wk in zip(nodes, w))
    D = shifted + e[js]
    W = int(math.ceil(P))
    nwin = D.size // W
    rms = np.sqrt(np.mean(D[:nwin * W].reshape(nwin, W) ** 2, axis=1))
    first = float(np.max(rms))
    last = float(rms[-1])
    tail = rms[nwin // 2:]
    t = (np.arange(tail.size) + 0.5) * W * dt
    with np.errstate(divide="ignore"):
        lr = np.log(np.maximum(tail, 1e-300))
    rate = float(np.polyfit(t, lr, 1)[0]) if tail.size >= 2 else math.nan
    # the run's own error over the last window: the scale of "periodic"
    scale = float(np.sqrt(np.mean(e[js[-W:]] ** 2)))
    ratio = last / scale if scale > 0 else math.inf
    conv = bool(ratio < decay and (rate < _FLAT_RATE or ratio < decay * decay))
    return (conv, P, first, last, rate) + ((ratio,) if with_ratio else ())


#: Samples of one run closer than this share of the wavelength along the
#: path are one point of the section (a periodic motion revisits its
#: points; a run of 48 000 frames fills ``x mod lambda`` at about 4e-5
#: ``lambda`` where it does not).
_SECTION_MERGE = 1e-9

#: The section criterion's level for "on the S-symmetric motion": the
#: decay of the 1e-3 criterion (:func:`periodicity_deviation`), not moved.
_SECTION_DECAY = 1e-3


def _section_record(errors, along):
    """The simulator's record of :func:`section_deviation` and
    :func:`section_tail` as float arrays ``(e, x)``; ValueError unless both
    are 1-D of one shape with at least 16 samples."""
    e = np.asarray(errors, float)
    x = np.asarray(along, float)
    if e.ndim != 1 or e.shape != x.shape:
        raise ValueError(f"errors and along must be 1-D of one shape, not {e.shape} "
                         f"and {x.shape}")
    if e.size < 16:
        raise ValueError(f"errors has {e.size} samples, fewer than 16")
    return e, x


def section_deviation(errors, along, wavelength):
    r"""Deviation from S-symmetry at equal position along the path.

    Over the last half of the run (frames ``K // 2 ... K - 1``),

    .. math::

        \sigma = \mathrm{RMS}_j\,[E(x_j + \lambda/2) + e_j] / \mathrm{RMS}_j\, e_j,

    where ``E`` interpolates the same samples ``(x_j mod lambda, e_j)`` by
    the 4-point Lagrange rule on the periodic section (samples closer than
    ``_SECTION_MERGE`` ``lambda`` averaged into one point).  On an
    S-symmetric invariant curve that is a graph over ``x`` (the error at a
    position does not depend on when the tool is there), ``sigma`` is the
    interpolation's floor; a motion that breaks the symmetry (the branch
    after a pitchfork) or is not a graph over ``x`` (a torus, a run still far
    from its curve) gives the size of that departure.  Unlike
    :func:`periodicity_deviation` it needs no half period and no frame
    shift, so it has no floor from a sampled error that is not band-limited
    (module docstring, the section criterion).

    Parameters
    ----------
    errors, along : ndarray, shape (K,)
        The simulator's record at camera frames (m): the error and the ``x``
        of its closest point.
    wavelength : float
        Of the sine (m), > 0.

    Returns
    -------
    float
        ``sigma`` (dimensionless); inf where the record is not finite, nan
        where the last half has fewer than 8 distinct positions.

    Raises
    ------
    ValueError
        If the arrays differ in shape or have fewer than 16 samples, or
        ``wavelength`` is not positive and finite.
    """
    e, x = _section_record(errors, along)
    lam = float(wavelength)
    if not (math.isfinite(lam) and lam > 0):
        raise ValueError(f"wavelength={wavelength!r} is not positive and finite")
    return _sigma(e[e.size // 2:], x[x.size // 2:], lam)


def _sigma(e, x, lam):
    """``sigma`` of :func:`section_deviation` over all of ``e``, ``x``."""
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(x))):
        return math.inf
    s = np.mod(x, lam)
    o = np.argsort(s, kind="stable")
    ss, ee = s[o], e[o]
    new = np.concatenate([[True], np.diff(ss) > _SECTION_MERGE * lam])
    g = np.cumsum(new) - 1
    cnt = np.bincount(g)
    ss = np.bincount(g, ss) / cnt
    ee = np.bincount(g, ee) / cnt
    if ss.size < 8:
        return math.nan
    # the periodic section, two points of overlap either side
    S2 = np.concatenate([ss[-2:] - lam, ss, ss[:2] + lam])
    E2 = np.concatenate([ee[-2:], ee, ee[:2]])
    t = np.mod(s + 0.5 * lam, lam)
    i = np.clip(np.searchsorted(S2, t, side="right") - 1, 1, S2.size - 3)
    xs = S2[np.stack([i - 1, i, i + 1, i + 2])]
    ys = E2[np.stack([i - 1, i, i + 1, i + 2])]
    Et = np.zeros_like(t)
    for a in range(4):
        w = np.ones_like(t)
        for b in range(4):
            if a != b:
                w *= (t - xs[b]) / (xs[a] - xs[b])
        Et += w * ys[a]
    scale = math.sqrt(float(np.mean(e * e)))
    if not scale > 0:
        return math.inf
    return float(math.sqrt(float(np.mean((Et + e) ** 2))) / scale)


#: The tail criterion (module docstring): at most this many windows over
#: the last half, at least ``_TAIL_MIN`` for a trend, and the standard
#: errors a rate must clear.
_TAIL_WINDOWS, _TAIL_MIN, _TAIL_SE = 16, 8, 3.0


def _slope(t, y):
    """Least-squares slope of ``y`` against ``t`` and its standard error."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    tc = t - t.mean()
    sxx = float(np.sum(tc * tc))
    b = float(np.sum(tc * (y - y.mean())) / sxx)
    res = y - y.mean() - b * tc
    se = math.sqrt(float(np.sum(res * res)) / (t.size - 2) / sxx) if t.size > 2 else math.inf
    return b, se


def section_tail(errors, along, wavelength, dt, half_period):
    r"""The trend of the deviation from S-symmetry over the run's last half.

    The last half (frames ``K // 2 ... K - 1``) is cut into ``n = min(16,
    floor((K - K // 2) / ceil(2 P)))`` equal windows (each at least a
    wavelength); ``sigma_w`` is :func:`section_deviation`'s quantity within
    window ``w`` alone, and ``ln sigma_w`` is fitted by least squares against
    the windows' mid times, over all ``n`` windows and over the last ``n //
    2`` (module docstring, the tail criterion).

    Parameters
    ----------
    errors, along : ndarray, shape (K,)
        The simulator's record at camera frames (m).
    wavelength : float
        Of the sine (m), > 0.
    dt : float
        Frame period (s), > 0.
    half_period : float
        ``P`` (frames), > 0 (:func:`periodicity_deviation`'s); nan gives no
        trend.

    Returns
    -------
    (float, float, float, float, int, float)
        ``(rate, se, rate_q, se_q, n, span)``: slope of ``ln sigma_w`` (1/s)
        and its standard error over the last half, the same over its second
        half, the window count and the last half's duration ``(K - K // 2)
        dt`` (s); the rates nan where ``n < 8``, the record is not finite or
        a window's ``sigma_w`` is not positive.

    Raises
    ------
    ValueError
        If the arrays differ in shape or have fewer than 16 samples, or
        ``wavelength``, ``dt`` or ``half_period`` is not positive (nan
        allowed for ``half_period``).
    """
    e, x = _section_record(errors, along)
    for name, v in (("wavelength", wavelength), ("dt", dt)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"{name}={v!r} is not positive and finite")
    P = float(half_period)
    if not (math.isnan(P) or (math.isfinite(P) and P > 0)):
        raise ValueError(f"half_period={half_period!r} is not positive (or nan)")
    j0 = e.size // 2
    span = (e.size - j0) * float(dt)
    nan = (math.nan, math.nan, math.nan, math.nan, 0, span)
    if math.isnan(P):
        return nan
    n = min(_TAIL_WINDOWS, (e.size - j0) // int(math.ceil(2 * P)))
    if n < _TAIL_MIN or not (np.all(np.isfinite(e)) and np.all(np.isfinite(x))):
        return nan[:4] + (int(max(n, 0)), span)
    W = (e.size - j0) // n
    sig = np.array([_sigma(e[j0 + w * W:j0 + (w + 1) * W], x[j0 + w * W:j0 + (w + 1) * W],
                           float(wavelength)) for w in range(n)])
    if not np.all(np.isfinite(sig) & (sig > 0)):
        return nan[:4] + (n, span)
    t = (j0 + (np.arange(n) + 0.5) * W) * float(dt)
    y = np.log(sig)
    r, se = _slope(t, y)
    rq, seq = _slope(t[n - n // 2:], y[n - n // 2:])
    return r, se, rq, seq, n, span


#: The least fall of ``ln sigma`` over a fitted span read as decaying.
_TAIL_FALL = 0.1


def _decaying(tail):
    r, se, rq, seq, _n, span = tail
    return bool(r + _TAIL_SE * se < 0 and rq + _TAIL_SE * seq < 0
                and r * span < -_TAIL_FALL and rq * span / 2 < -_TAIL_FALL)


def _growing(tail):
    r, se, rq, seq, _n, _span = tail
    return bool(r - _TAIL_SE * se > _FLAT_RATE and rq - _TAIL_SE * seq > _FLAT_RATE)


def tail_state(run):
    """The tail criterion's state of one run (module docstring, rule 2).

    Parameters
    ----------
    run : PeriodicityRun
        With ``section``, ``ratio`` and ``tail``.

    Returns
    -------
    {"on", "converging", "left", "undecided"}
        ``"on"``: on the S-symmetric motion (``section < 1e-3``, not
        growing); ``"converging"``: ``section >= 1e-3``, decaying, ``D <
        0.1``; ``"left"``: diverged, or ``section >= 1e-3`` with a measured
        trend that is not decaying; ``"undecided"`` otherwise (growing
        below 1e-3, decaying from ``D >= 0.1``, no trend, no reading).
    """
    if run.diverged:
        return "left"
    sig = run.section
    if math.isnan(sig):
        return "undecided"
    tail = tuple(run.tail)
    if sig < _SECTION_DECAY:
        return "undecided" if _growing(tail) else "on"
    if math.isnan(tail[0]) or math.isnan(tail[2]):
        return "undecided"
    if _decaying(tail):
        return "converging" if run.ratio < _LEFT else "undecided"
    return "left"


def tail_verdict(lo, hi, plo=None, phi=None):
    """The tail criterion's verdict (module docstring, rule 3): is the
    simulator's boundary between two runs?

    Parameters
    ----------
    lo, hi : PeriodicityRun
    plo, phi : bool or None
        At a ``+1`` crossing: is the run's half period the primary orbit's
        (False: another orbit's; None: not checked).  ``plo`` False fails
        the lower run; ``phi`` False makes a settled upper run one that has
        left the primary orbit.

    Returns
    -------
    bool
    """
    below = tail_state(lo) in ("on", "converging") and plo is not False
    s_hi = tail_state(hi)
    above = s_hi == "left" or (s_hi in ("on", "converging") and phi is False)
    return bool(below and above)


def periodicity_bracket(cases, kd_ref, *, rel=0.005, rate_ref=None, decay=1e-3,
                        min_periods=12, max_frames=12000):
    """The simulator at ``k_d (1 -/+ rel)`` around reference boundaries.

    Parameters
    ----------
    cases : sequence of analysis.validate.ValidationCase
        Path cases of one user.
    kd_ref : sequence of float
        The boundary to bracket per case (the orbit's Floquet boundary).
    rel : float
        Relative half-width in ``k_d``.
    rate_ref : sequence of float, optional
        Expected decay rate (1/s, < 0) at the lower end, for the horizon only
        (default: ``min_periods`` half periods).
    decay : float
    min_periods, max_frames : int
        Horizon bounds (half periods, frames).

    Returns
    -------
    list of (PeriodicityRun, PeriodicityRun)
        Lower and upper run per case.
    """
    from models.simulate import simulate
    from models.tasks import SinePath
    from models.users import HumanModel

    cases = tuple(cases)
    kd_ref = [float(k) for k in kd_ref]
    geom = SinePath()
    half_arc = float(geom.arc_length(0.0, geom.wavelength / 2))
    def horizon(i):
        d = cases[i].design()
        dt = d["sensor_period"]
        P = half_arc / (d["c"] * d["force"]) / dt
        f = min_periods * P
        if rate_ref is not None and rate_ref[i] is not None and rate_ref[i] < 0:
            f = max(f, 1.5 * math.log(1 / decay) / -rate_ref[i] / dt + 4 * P)
        return int(min(max_frames, math.ceil(f)))

    groups = {}
    for i, case in enumerate(cases):
        if case.task != "path":
            raise ValueError(f"cases contains a {case.task!r} case: the sine path only")
        if not (0 < kd_ref[i] < 1):
            continue
        d = case.design()
        # one simulate call a timing structure, at the longest horizon of its
        # cases (a call per horizon octave was tried: the horizon planned from
        # the lower run's Floquet exponent is then too short for the start's
        # transient at steep crossings, c_tau 0 and 0.6, 4 N, no latency:
        # 1816 frames, not converged, against 7261 frames in the structure's
        # batch, converged)
        key = (case.user,) + tuple(d[k] for k in _STRUCTURE) + (
            (d["human_delay"],) if case.user == "human" else ())
        groups.setdefault(key, []).append(i)
    out = [None] * len(cases)
    for key, idx in groups.items():
        user = key[0]
        d0 = cases[idx[0]].design()
        dt = d0["sensor_period"]
        frames = max(horizon(i) for i in idx)
        length = 0.0
        dur = frames * dt
        arrays = {k: [] for k in ("c", "c_tau", "force", "human_gain", "k_d")}
        for i in idx:
            d = cases[i].design()
            length = max(length, 2.0 * d["c"] * d["force"] * dur + 0.1)
            for sgn in (-1.0, 1.0):
                for k in ("c", "c_tau", "force", "human_gain"):
                    arrays[k].append(d[k])
                arrays["k_d"].append(kd_ref[i] * (1 + sgn * rel))
        kw = {k: d0[k] for k in _STRUCTURE}
        if user == "human":
            kw.update(human_delay=d0["human_delay"],
                      human=HumanModel(push_variation=0.0, tremor=0.0))
        else:
            arrays.pop("human_gain")
        r = simulate("path", user, duration=dur, progress=False,
                     path=SinePath(end=geom.start + length),
                     **{k: np.array(v) for k, v in arrays.items()}, **kw)
        for n, i in enumerate(idx):
            pair = []
            for b in (2 * n, 2 * n + 1):
                conv, Pm, f, la, rt, ratio = periodicity_deviation(
                    r.errors[:, b], r.along[:, b], geom.wavelength, dt, decay=decay,
                    with_ratio=True)
                sec = (math.inf if r.diverged[b] else
                       section_deviation(r.errors[:, b], r.along[:, b], geom.wavelength))
                tail = ((math.nan,) * 4 + (0, math.nan) if r.diverged[b] else
                        section_tail(r.errors[:, b], r.along[:, b], geom.wavelength, dt, Pm))
                pair.append(PeriodicityRun(float(arrays["k_d"][b]),
                                           conv and not bool(r.diverged[b]), Pm, f, la, rt,
                                           frames, bool(r.diverged[b]),
                                           math.inf if r.diverged[b] else ratio, sec, tail))
            out[i] = tuple(pair)
    return out


def transition_verdict(lo, hi):
    """Is the simulator's sharp transition between two runs?

    Where the loop on the straight stretches is above its straight-path
    boundary (c_tau 0.6, 4 N, 1-2 frames of latency) the runs do not settle
    to 1e-3 of their error anywhere: below the transition the deviation stays
    on a flat floor of 1e-4 to 8e-3 of the error that moves irregularly with
    ``k_d`` (measured over 1300 s runs; the half period is not a whole number
    of frames, and the frame grid's phase against the curve modulates the
    motion), and at the transition it jumps to 0.4-1.6 of the error within
    1-3 % in ``k_d`` (c_tau 0.6, 4 N, one frame, no servo delay: 8.3e-3 at
    k_d 0.1842, 0.62 at 0.189; two frames: 2.5e-3 at 0.1787, 0.92 at 0.1805).
    This reading brackets that jump: ``lo`` near periodic (``ratio <
    _NEAR`` = 1e-2 and slope below ``_FLAT_RATE``, or converged) and ``hi``
    left (``ratio >= _LEFT`` = 0.1, or diverged).  Between the two levels
    neither holds: undecided, never agreeing.

    Parameters
    ----------
    lo, hi : PeriodicityRun

    Returns
    -------
    bool
    """
    return bool(_near_periodic(lo) and _left_orbit(hi))


def _near_periodic(run):
    return bool(run.converges or (not run.diverged and run.ratio < _NEAR
                                  and run.rate < _FLAT_RATE))


def _left_orbit(run):
    return bool(run.diverged or (not math.isnan(run.ratio) and run.ratio >= _LEFT))


def section_verdict(lo, hi):
    """The section criterion (module docstring): is the simulator's boundary
    between two runs?

    ``lo`` is on the S-symmetric motion (``lo.section < _SECTION_DECAY`` =
    1e-3, not diverged) and ``hi`` has left it (:func:`transition_verdict`'s
    test: ``hi.ratio >= 0.1`` or diverged).  A run without a section reading
    (nan) is not on the motion: undecided, never agreeing.

    Parameters
    ----------
    lo, hi : PeriodicityRun

    Returns
    -------
    bool
    """
    return bool(_on_symmetric(lo) and _left_orbit(hi))


def _on_symmetric(run):
    return bool(not run.diverged and run.section < _SECTION_DECAY)


def circle_convergence(radius, k_d, *, duration, decay=1e-3, **design):
    """Does the generic simulator's run on a circle settle on its steady turn?

    On a circle the orbit is a relative equilibrium (constant error in the
    frame that turns with the tool), so the run converges exactly when the
    frame-to-frame change ``D_j = e_{j+1} - e_j`` decays.
    :func:`models.fixtures.simulate.simulate_fixture` (perfect user, the
    fixture's own geometry and law) on :class:`models.fixtures.Circle`.

    Parameters
    ----------
    radius : float
        (m).
    k_d : float
    duration : float
        (s), at most 600.
    decay : float
        Required decay of the RMS of ``D`` from its largest window to the
        last (windows of 30 frames).
    **design
        Path keywords (``c``, ``c_tau``, ``force``, timing, ``error_scale``).

    Returns
    -------
    (bool, float, float)
        Converges, rate of ``ln RMS D`` over the second half (1/s), and the
        steady error at the end (m).
    """
    from models.fixtures import Circle
    from models.fixtures.simulate import simulate_fixture

    run = simulate_fixture(Circle(radius=float(radius)), duration=float(duration),
                           k_d=float(k_d), **design)
    if run.diverged:
        return False, math.inf, math.nan
    e = run.error[:, 0]
    D = np.diff(e)
    W = 30
    nwin = D.size // W
    rms = np.sqrt(np.mean(D[:nwin * W].reshape(nwin, W) ** 2, axis=1))
    dt = float(run.time[1] - run.time[0])
    tail = rms[nwin // 2:]
    t = (np.arange(tail.size) + 0.5) * W * dt
    rate = float(np.polyfit(t, np.log(np.maximum(tail, 1e-300)), 1)[0])
    return bool(rms[-1] < decay * np.max(rms) and rate < 0), rate, float(e[-1])
