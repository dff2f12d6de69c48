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
           "transition_verdict", "circle_convergence"]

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
                pair.append(PeriodicityRun(float(arrays["k_d"][b]),
                                           conv and not bool(r.diverged[b]), Pm, f, la, rt,
                                           frames, bool(r.diverged[b]),
                                           math.inf if r.diverged[b] else ratio))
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
