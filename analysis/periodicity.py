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
position along the path, not a whole number: ``e_{j + P}`` by Lagrange
interpolation of order 7 at the fixed fractional offset, exact to about
``(omega h)^8`` of the offset) therefore decays to zero on the stable side
and not on the unstable side.  Verdict per run: **converges** when the RMS
of ``D`` over the last window of ``ceil(P)`` frames is below ``decay`` (default
1e-3) times the RMS of the error itself there (the run is periodic to that
fraction of its own offset) and either the least-squares slope of ``ln
RMS D`` over the second half is below ``_FLAT_RATE`` = 2e-3 /s (flat or
decaying: the interpolation and rounding floor, 1e-8 of the offset on the
paper's design and 1e-6 to 1e-4 at the largest offsets, flattens the slope
of a converged run to within +-1e-3 /s) or the ratio is below
``decay^2``; otherwise **does not converge** (a bounded oscillation about
an unstable orbit keeps ``D`` of the size of the error; an orbit that
ceases to exist leaves a quasi-periodic motion with ``D`` at 0.1-0.5 of
the error, c_tau 0.6, 4 N, one frame of latency, 1 % past the last orbit).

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

__all__ = ["PeriodicityRun", "periodicity_deviation", "periodicity_bracket", "circle_convergence"]

#: Largest slope of ``ln RMS D`` (1/s) read as flat: a converged run's
#: deviation ends on the interpolation and rounding floor, 1e-6 to 1e-4 of
#: the error at the large offsets (c_tau 0.6, 4 N, 1-2 frames of latency:
#: the orbit carries a 10-frame oscillation on the straight stretches), where
#: the measured slope is within +-1e-3 /s; an unstable orbit grows at its
#: Floquet exponent, 0.1-1 /s at 0.5 % above the boundary in the measured cases.
_FLAT_RATE = 2e-3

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
    """

    k_d: float
    converges: bool
    half_period_frames: float
    rms_first: float
    rms_last: float
    rate: float
    frames: int
    diverged: bool


def _lagrange_weights(frac, order=8):
    """Weights of ``f(m + frac)`` from ``f(m - order/2 + 1 ... m + order/2)``."""
    nodes = np.arange(order) - (order // 2 - 1)
    w = np.ones(order)
    for i in range(order):
        for k in range(order):
            if k != i:
                w[i] *= (frac - nodes[k]) / (nodes[i] - nodes[k])
    return nodes, w


def periodicity_deviation(errors, along, wavelength, dt, *, decay=1e-3):
    """Verdict of one recorded run: ``(converges, P, rms_first, rms_last,
    rate)`` (module docstring).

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
    """
    e = np.asarray(errors, float)
    a = np.asarray(along, float)
    K = e.size
    if not np.all(np.isfinite(e)):
        return False, math.nan, math.nan, math.nan, math.nan
    # P from the crossings of a = a_0 + w lambda/2 over the second half
    half = 0.5 * wavelength
    j0 = K // 2
    levels = np.arange(math.ceil(a[j0] / half), math.floor(a[-1] / half) + 1) * half
    idx = np.interp(levels, a, np.arange(K))
    if idx.size < 3:
        return False, math.nan, math.nan, math.nan, math.nan
    P = float((idx[-1] - idx[0]) / (idx.size - 1))
    m = int(math.floor(P))
    nodes, w = _lagrange_weights(P - m)
    lo = -int(nodes[0])
    hi = K - m - int(nodes[-1])
    if hi - lo < 4 * P:
        return False, P, math.nan, math.nan, math.nan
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
    return conv, P, first, last, rate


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
    groups = {}
    for i, case in enumerate(cases):
        if case.task != "path":
            raise ValueError(f"cases contains a {case.task!r} case: the sine path only")
        if not (0 < kd_ref[i] < 1):
            continue
        d = case.design()
        key = (case.user,) + tuple(d[k] for k in _STRUCTURE) + (
            (d["human_delay"],) if case.user == "human" else ())
        groups.setdefault(key, []).append(i)
    out = [None] * len(cases)
    for key, idx in groups.items():
        user = key[0]
        d0 = cases[idx[0]].design()
        dt = d0["sensor_period"]
        frames, length = 0, 0.0
        for i in idx:
            d = cases[i].design()
            V = d["c"] * d["force"]
            P = half_arc / V / dt
            f = min_periods * P
            if rate_ref is not None and rate_ref[i] is not None and rate_ref[i] < 0:
                f = max(f, 1.5 * math.log(1 / decay) / -rate_ref[i] / dt + 4 * P)
            frames = max(frames, int(min(max_frames, math.ceil(f))))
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
                conv, Pm, f, la, rt = periodicity_deviation(
                    r.errors[:, b], r.along[:, b], geom.wavelength, dt, decay=decay)
                pair.append(PeriodicityRun(float(arrays["k_d"][b]),
                                           conv and not bool(r.diverged[b]), Pm, f, la, rt,
                                           frames, bool(r.diverged[b])))
            out[i] = tuple(pair)
    return out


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
