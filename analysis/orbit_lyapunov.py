r"""Transverse Lyapunov exponent along the simulator's own trajectory.

The Floquet reading of :mod:`analysis.orbit_floquet` needs a periodic
orbit: the sine scaled by ``r`` so that half a wavelength takes a whole
number ``M`` of frames.  Where the count moves with the scale itself (large
offsets, c_tau 0.6, 4 N, 1-2 frames of latency) no whole-frame orbit stands
over the range that matters, while the simulator on the unscaled sine moves
on an invariant curve of the frame map whose rotation is not a whole number
of frames a half wavelength: a quasi-periodic motion.  The Lyapunov
exponents generalise the Floquet exponents to it (for a periodic orbit they
are ``ln |mu_k| / period``), and are read along the trajectory itself.

Method
------
1. **Trajectory.**  The frame map ``G`` of :mod:`analysis.orbit_floquet`
   (equal to :func:`models.simulate.simulate`'s path tick loop to rounding,
   tested there) is run from the simulator's start (on the curve at ``x =
   0``, zero error, zero commands in the delay line, the frames before the
   first one the start's tangent), ``frames`` frames in all.
2. **Tangent cocycle.**  Along frames ``settle / 2 ... frames``, the
   Jacobian ``DG(X_j)`` (the same linearisation the orbit code uses: the
   camera-measured tangent's lag, the servo delay line, the operator's
   delay, all in the state) is applied to ``k`` tangent columns by complex
   step (``Im G(X_j + i h V) / h``, ``h = 1e-30``: exact to rounding), in the
   state scaled by :meth:`_FrameMap.scales`.
3. **QR.**  ``k`` tangent columns (a seeded random start), ``D = DG(X_j)
   Q_j = Q_{j+1} R_{j+1}`` every frame; ``lambda_i = <ln |R_ii|> / (N T)``
   (1/s), the leading ``k`` exponents in Gram-Schmidt order.  No projection
   on an estimated direction: once the columns have converged (at the rate
   of the gaps between exponents) ``span(Q_1..Q_i)`` is the subspace of the
   ``i`` fastest-growing directions, whatever they are.
4. **The neutral exponent, by its direction.**  On an invariant curve
   ``X_j = Gamma(theta_0 + j omega)``, ``G(Gamma(theta)) = Gamma(theta +
   omega)`` gives ``DG Gamma'(theta_j) = Gamma'(theta_{j+1})``: the flow's
   tangent (the phase along the curve) is an invariant direction with
   exponent 0, whatever the others are.  Its Gram-Schmidt index is the
   first ``i`` whose ``span(Q_1..Q_i)`` holds the trajectory's own tangent
   (distance below ``_NEUTRAL_OFF`` = 0.1, weighted mean over the window;
   reported for every ``i``); the tangent is estimated from the trajectory's
   states by a band-limited derivative in ``j`` (Kaiser-windowed ``(-1)^m /
   m``, 96 taps a side, beta 28: exact to 3e-12 from 0.003 to 0.45 cycles a
   frame).  The neutral exponent is that index's, separated by direction,
   not by being the smallest in magnitude (near a crossing the top
   transverse exponent is as small); the top transverse exponent is the
   largest of the others.  Projecting the columns on the complement of the
   estimated tangent instead (the quotient cocycle) was tried and dropped:
   the estimate's error (a distance of 1.5e-2 at c_tau 0.6, 4 N, two frames,
   one tick, where the trajectory still approaches its curve) moved the
   exponent by 1 %, and by 20 % with an eighth-order central difference;
   the Gram-Schmidt exponents do not depend on the estimate.  Where no
   index holds the tangent, the largest exponent is reported (an upper
   bound of the top transverse one) and the note says so.
5. **Averages.**  ``<.>`` is the weighted Birkhoff average over frames
   ``settle ... frames`` with the weight ``exp(-1 / (s (1 - s)))`` (``s`` the
   position in the window): for a smooth quasi-periodic motion it converges
   faster than any power of the window (Das, Sander, Saiki & Yorke 2017),
   against ``1/W`` for the plain mean; on a periodic orbit it equals the
   Floquet exponent once the QR frame has converged.
6. **Convergence estimate.**  The same averages over the window's first
   and second halves; ``error`` is the larger difference of either from the
   whole window's (two horizons and a block spread in one).  A trajectory
   still approaching its attractor, or one that leaves the curve within the
   window, shows here.

Zero crossing
-------------
:func:`lyapunov_boundary` steps up in ``k_d`` by 1 % from a start until the
estimate is no longer transversely stable (``exponent + error < 0`` with
the trajectory on the S-symmetric motion, ``ratio < 0.1``) and bisects in
``ln g`` to ``xtol``: a bisection on the exponent with its error estimate.
The error maps to ``k_d`` through the slope of the exponent against
``k_d`` (the line through the bracket's stable end and the stable
evaluation a step below): ``delta k_d = error / (d lambda / d k_d)``, and
``kd_error`` also covers the distance from the bracket to that line's zero
(the estimate's error grows near the crossing, so the bracket's stable end
can sit below the zero).  With ``extend`` (e.g. ``(24000, 48000)``, the
horizon rule of ``scripts/sine_periodicity.py``'s tail columns) an
evaluation that is undecided (on the motion, ``|exponent| <= error``) is
repeated at the longer horizons in turn, and the first decided one (or the
last) counts: the error falls with the window, so the bisection is not
stopped by the window's error where a longer trajectory decides.  Past the crossing the trajectory is on another
motion (after a Neimark-Sacker crossing a torus, whose top transverse
exponent is 0 itself): the exponent there is not negative, which is what
the bisection reads.

What it is not
--------------
A numerical estimate along one finite trajectory, NOT a proof of
stability: no certificate, the trajectory's own rounding, a finite window
(error estimated, not bounded), and only the trajectory's attractor is
read (past a jump the trajectory is on another motion; ``ratio`` says how
far from half-wave periodicity it is).  Every result says "not proved".

Assumptions (stated in every result): those of
:data:`analysis.orbit_floquet.ORBIT_ASSUMPTIONS` for the map, the unscaled
curve (``r = 1``), the simulator's start.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from analysis.orbit_floquet import SineGeometry, _FrameMap

__all__ = ["TransverseLyapunov", "LyapunovBoundary", "transverse_lyapunov",
           "lyapunov_boundary", "LYAPUNOV_METHOD", "LYAPUNOV_ASSUMPTIONS"]

LYAPUNOV_METHOD = ("transverse Lyapunov exponent along the frame map's trajectory from "
                   "the simulator's start: complex-step tangent cocycle, QR every frame, "
                   "the neutral exponent identified by the trajectory's own tangent "
                   "(band-limited derivative) lying in the Gram-Schmidt span, weighted "
                   "Birkhoff average over the settled window, error from the window's "
                   "two halves")
LYAPUNOV_ASSUMPTIONS = ("simulator path tick loop (camera without noise, perfect user or the "
                        "display operator with constant push, no tremor, no arm, no "
                        "controller dynamics); the unscaled curve; the simulator's start")
_NOT_PROVED = ("NOT PROVED: a finite-time numerical estimate along one trajectory, "
               "not a certificate")

_H = 1e-30
_FD_HALF, _FD_BETA = 96, 28.0     # the tangent's derivative filter (taps a side, Kaiser)
#: The trajectory's unit tangent lies in span(Q_1..Q_i) when its distance
#: from it is below this (mean over the window): measured 1e-11 on an
#: orbit, 1e-3 to 3e-2 on the large-offset sine cases, against 0.3-1 off it.
_NEUTRAL_OFF = 0.1


@dataclass(frozen=True)
class TransverseLyapunov:
    """The top transverse Lyapunov exponent at one gain (not proved).

    Attributes
    ----------
    k_d : float
    exponent : float
        Top transverse exponent ``lambda_1`` (1/s), the whole window.
    error : float
        Convergence estimate (1/s): the larger difference of the window's
        halves from the whole.
    halves : (float, float)
        ``lambda_1`` over the first and second half of the window (1/s).
    spectrum : ndarray
        The ``k`` leading exponents (1/s), Gram-Schmidt order, the neutral
        one included.
    transverse : ndarray
        ``spectrum`` without the neutral exponent.
    neutral : float
        The neutral exponent (1/s; 0 on an invariant curve), nan where its
        direction was not identified.
    neutral_index : int
        Its Gram-Schmidt index (1-based; -1: not identified).
    neutral_offsets : ndarray
        The trajectory's unit tangent's distance from ``span(Q_1..Q_i)``,
        ``i = 1..k`` (weighted mean over the window).
    ratio : float
        The trajectory's deviation from half-wave periodicity over its
        error in the last half period (:func:`analysis.periodicity.
        periodicity_deviation` on the map's camera errors): small on the
        invariant curve, 0.1-1 past a jump.
    frames, settle : int
        Trajectory length and the frames before the averaging window.
    period_s : float
        Frame period ``N T`` (s).
    verdict : str
        ``"transversely stable (estimate)"``, ``"transversely unstable
        (estimate)"`` or ``"undecided"`` (``|exponent| <= error``).
    proved : bool
        Always False.
    note : str
        What was computed and that it is not proved.
    method, assumptions : str
    """

    k_d: float
    exponent: float
    error: float
    halves: tuple
    spectrum: np.ndarray = field(repr=False)
    transverse: np.ndarray = field(repr=False, default=None)
    neutral: float = math.nan
    neutral_index: int = -1
    neutral_offsets: np.ndarray = field(repr=False, default=None)
    ratio: float = math.nan
    frames: int = 0
    settle: int = 0
    period_s: float = math.nan
    verdict: str = "undecided"
    proved: bool = False
    note: str = ""
    method: str = LYAPUNOV_METHOD
    assumptions: str = LYAPUNOV_ASSUMPTIONS

    def to_dict(self):
        """JSON-ready fields (``proved`` always False)."""
        d = {k: getattr(self, k) for k in ("k_d", "exponent", "error", "neutral",
                                           "neutral_index", "ratio", "frames", "settle",
                                           "period_s", "verdict", "proved", "note",
                                           "method", "assumptions")}
        d["halves"] = list(self.halves)
        for k in ("spectrum", "transverse", "neutral_offsets"):
            v = getattr(self, k)
            d[k] = None if v is None else [float(x) for x in v]
        return d

    def to_json(self):
        return json.dumps(self.to_dict(), default=float)

    def __str__(self):
        return (f"k_d = {self.k_d:.6g}: top transverse Lyapunov exponent "
                f"{self.exponent:+.4g} +- {self.error:.2g} 1/s ({self.verdict}; neutral "
                f"{self.neutral:+.2g} 1/s at index {self.neutral_index}; ratio "
                f"{self.ratio:.2g}; {self.frames} frames, window from {self.settle}); "
                f"{_NOT_PROVED}")


def _bump(W):
    s = (np.arange(W) + 0.5) / W
    w = np.exp(-1.0 / (s * (1.0 - s)))
    return w / w.sum()


def _trajectory(m, kd, frames, q, x0=None):
    """States at frame starts, (frames + 1, n), from the simulator's start
    (or from ``x0``)."""
    X = np.zeros((m.lay.n, 1))
    if x0 is None:
        (px, py), (tx, ty) = m.geom.start(0.0)
        X[0], X[1] = px, py
        for a, b, _c in m.lay.ring:
            X[a], X[b] = tx, ty
    else:
        X[:, 0] = np.asarray(x0, float)
    out = np.empty((frames + 1, m.lay.n))
    out[0] = X[:, 0]
    with np.errstate(all="ignore"):
        for j in range(frames):
            X = m.step(X, q, kd)
            out[j + 1] = X[:, 0]
            if not np.all(np.isfinite(X)):
                out[j + 1:] = np.nan
                break
    return out


def _derivative_filter(half=_FD_HALF, beta=_FD_BETA):
    """Band-limited derivative ``h_m = (-1)^m / m`` (``h_0 = 0``), Kaiser
    window: ``sum_m h_m x_{j-m} = i kappa x_j`` for ``x_j = e^{i kappa j}``
    to 3e-12 relative from 0.003 to 0.45 cycles a frame (96 taps a side,
    beta 28; measured against the closed form)."""
    m = np.arange(-half, half + 1)
    h = np.zeros(m.size)
    nz = m != 0
    h[nz] = (-1.0) ** m[nz] / m[nz]
    return m, h * np.kaiser(2 * half + 1, beta)


def _tangents(S):
    """The trajectory's tangent ``d X_j / d j`` at frames ``_FD_HALF ...
    len - 1 - _FD_HALF`` (rows of ``S``, scaled states; zero elsewhere): the
    band-limited derivative of :func:`_derivative_filter` after removing
    each row's linear trend (the advance along the path), whose slope is
    added back."""
    K = S.shape[0]
    j = np.arange(K, dtype=float)
    A = np.vstack([np.ones(K), j]).T
    coef, *_ = np.linalg.lstsq(A, S, rcond=None)
    R = S - A @ coef
    m, h = _derivative_filter()
    half = _FD_HALF
    V = np.zeros_like(S)
    for mm, hh in zip(m, h):
        if hh:
            V[half:K - half] += hh * R[half - mm:K - half - mm]
    V[half:K - half] += coef[1]
    return V


def _ratio(m, states, q):
    from analysis.periodicity import periodicity_deviation

    if not isinstance(m.geom, SineGeometry):
        return math.nan
    px, py = states[:, 0], states[:, 1]
    _tx, _ty, e = m.geom.closest(px, py, q)
    with np.errstate(all="ignore"):
        res = periodicity_deviation(e, px, m.geom.wavelength * q, m.N * m.T,
                                    with_ratio=True)
    return float(res[-1])


def _averages(logs, w):
    return logs.T @ w


def transverse_lyapunov(k_d, user="perfect", *, frames=24000, settle=None, k=None, geom=None,
                        q=1.0, x0=None, seed=0, **design):
    """Top transverse Lyapunov exponent along the simulator's trajectory.

    Parameters
    ----------
    k_d : float
        In ``(0, 1)``.
    user : {"perfect", "human"}
        The perfect user or the display operator (constant push, no tremor).
    frames : int
        Trajectory length in camera frames, at least 400.
    settle : int, optional
        Frames before the averaging window (default ``frames // 3``); the
        tangent columns start at ``settle // 2``.
    k : int, optional
        Leading exponents computed (the neutral one among them), in ``[1,
        n]`` (``n`` the state's dimension; default ``min(4, n)``).
    geom : SineGeometry, optional
        Default the paper's sine.
    q : float
        The curve's scale (1: the unscaled sine; the tests use an orbit's
        ``r`` to compare with its Floquet exponents).
    x0 : ndarray, optional
        The state to start from (default the simulator's start; the tests
        start on an orbit).
    seed : int
        Of the tangent columns' random start.
    **design
        Path keywords of :func:`models.params.paper_design`.

    Returns
    -------
    TransverseLyapunov
        Not proved (its ``proved`` is False and its note says so).

    Raises
    ------
    ValueError
        For ``k_d``, ``frames``, ``settle`` or ``k`` out of range.
    """
    kd = float(k_d)
    if not (0.0 < kd < 1.0):
        raise ValueError(f"k_d={k_d!r} is outside (0, 1)")
    frames = int(frames)
    if frames < 400:
        raise ValueError(f"frames={frames!r} is below 400")
    settle = frames // 3 if settle is None else int(settle)
    if not (2 * _FD_HALF <= settle <= frames - 100):
        raise ValueError(f"settle={settle!r} is outside [{2 * _FD_HALF}, frames - 100 = "
                         f"{frames - 100}]")
    geom = SineGeometry() if geom is None else geom
    design = {kk: v for kk, v in design.items() if kk != "k_d"}
    m = _FrameMap(geom, user, design)
    n = m.lay.n
    k = min(4, n) if k is None else k
    if not (1 <= int(k) <= n):
        raise ValueError(f"k={k!r} is outside [1, {n}]")
    k = int(k)
    if x0 is not None and np.shape(x0) != (n,):
        raise ValueError(f"x0 has shape {np.shape(x0)}, not ({n},)")
    sc = m.scales()
    states = _trajectory(m, kd, frames + _FD_HALF + 1, q, x0)
    dt = m.N * m.T
    if not np.all(np.isfinite(states)):
        j = int(np.argmax(~np.all(np.isfinite(states), axis=1)))
        note = (f"the trajectory diverged at frame {j}: exponent +inf; {_NOT_PROVED}")
        return TransverseLyapunov(k_d=kd, exponent=math.inf, error=0.0,
                                  halves=(math.inf, math.inf),
                                  spectrum=np.full(k, math.inf), ratio=math.inf,
                                  frames=frames, settle=settle, period_s=dt,
                                  verdict="transversely unstable (estimate)", note=note)
    S = states / sc
    Vt = _tangents(S)
    t0 = max(_FD_HALF, settle // 2)
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, k)))
    W = frames - settle
    logs = np.empty((W, k))
    off = np.empty((W, k))          # |v - proj_{Q_1..Q_i} v| / |v|, i = 1..k
    with np.errstate(all="ignore"):
        for j in range(t0, frames):
            Z = states[j][:, None] + 1j * _H * (Q * sc[:, None])
            Y = m.step(Z, q, kd)
            D = (Y.imag / _H) / sc[:, None]          # DG Q in scaled coordinates
            Q, R = np.linalg.qr(D)
            if j >= settle:
                i = j - settle
                logs[i] = np.log(np.abs(np.diag(R)))
                u = Vt[j + 1] / np.linalg.norm(Vt[j + 1])
                c2 = np.cumsum((Q.T @ u) ** 2)
                off[i] = np.sqrt(np.maximum(1.0 - c2, 0.0))
    wt = _bump(W)
    h = W // 2
    lam = _averages(logs, wt) / dt
    lam1 = _averages(logs[:h], _bump(h)) / dt
    lam2 = _averages(logs[h:], _bump(W - h)) / dt
    offm = _averages(off, wt)
    # the neutral exponent: the first Gram-Schmidt index whose span holds
    # the trajectory's tangent (its distance from span(Q_1..Q_i) drops)
    hit = np.nonzero(offm < _NEUTRAL_OFF)[0]
    idx = int(hit[0]) if hit.size else None
    if idx is None:
        # not identified: the largest exponent (an upper bound of the top
        # transverse one) is reported, and the note says so
        sel = 0
        neutral = math.nan
        ident = (f"neutral direction NOT identified (the tangent's distance from "
                 f"span(Q_1..Q_{k}) is {offm[-1]:.2g}): the largest exponent is "
                 f"reported, an upper bound of the top transverse one")
    else:
        rest = [i for i in range(k) if i != idx]
        sel = max(rest, key=lambda i: lam[i]) if rest else 0
        neutral = float(lam[idx])
        ident = (f"neutral exponent {neutral:+.2g} 1/s at Gram-Schmidt index {idx + 1} "
                 f"(the tangent's distance from the span up to it "
                 f"{offm[idx]:.1e}, before it {offm[idx - 1] if idx else 1.0:.2g})")
    top = float(lam[sel])
    first, second = float(lam1[sel]), float(lam2[sel])
    err = float(max(abs(first - top), abs(second - top)))
    verdict = ("undecided" if not abs(top) > err else
               "transversely stable (estimate)" if top < 0 else
               "transversely unstable (estimate)")
    ratio = _ratio(m, states[:frames + 1], q)
    note = (f"top transverse Lyapunov exponent {top:+.4g} +- {err:.2g} 1/s over frames "
            f"{settle}-{frames} of the trajectory from the "
            f"{'simulator' if x0 is None else 'given'} start; {ident}; deviation from "
            f"half-wave periodicity {ratio:.2g} of the error; {_NOT_PROVED}")
    transverse = np.array([lam[i] for i in range(k) if i != idx])
    return TransverseLyapunov(k_d=kd, exponent=top, error=err, halves=(first, second),
                              spectrum=lam, transverse=transverse, neutral=neutral,
                              neutral_index=-1 if idx is None else idx + 1,
                              neutral_offsets=offm, ratio=ratio,
                              frames=frames, settle=settle, period_s=dt, verdict=verdict,
                              note=note)

#: A trajectory whose deviation from half-wave periodicity reaches this
#: share of its error has left the S-symmetric motion (the value of
#: :data:`analysis.periodicity._LEFT`): its exponents are another motion's.
_LEFT = 0.1


@dataclass(frozen=True)
class LyapunovBoundary:
    """Where the top transverse Lyapunov exponent reaches 0 (not proved).

    Attributes
    ----------
    kd_star : float
        The bracket's geometric middle in ``g`` (the bisection's result).
    kd_error : float
        The larger of the bracket's width and the distance from ``kd_star``
        to the zero of the line through the exponents at ``bracket[0]`` and
        at the stable evaluation a step below it, plus the exponents'
        convergence estimate mapped to ``k_d`` by that line's slope
        (``error / slope``); the bracket's width alone where the line does
        not rise.
    slope : float
        That line's ``d lambda / d k_d`` (1/s per unit ``k_d``; nan without
        a stable evaluation a step below).
    bracket : (float, float)
        The highest ``k_d`` whose estimate is transversely stable on the
        S-symmetric motion (``exponent + error < 0``, ``ratio < 0.1``) and
        the lowest above it whose estimate is not (bisection in ``ln g`` to
        ``xtol``).
    ended_by : {"exponent", "left the motion"}
        Why the upper end is not stable: its exponent is not negative beyond
        its error, or the trajectory left the S-symmetric motion (``ratio >=
        0.1``) with a negative exponent (then the exponent's zero is not
        reached along the trajectory, and the reading is the trajectory's
        departure: the note says so).
    evaluations : tuple of TransverseLyapunov
        Every evaluation, by ``k_d``.
    proved : bool
        Always False.
    note : str
    method, assumptions : str
    """

    kd_star: float
    kd_error: float
    slope: float
    bracket: tuple
    ended_by: str
    evaluations: tuple = field(repr=False)
    proved: bool = False
    note: str = ""
    method: str = LYAPUNOV_METHOD
    assumptions: str = LYAPUNOV_ASSUMPTIONS

    def to_dict(self):
        """JSON-ready fields (``proved`` always False)."""
        return {"kd_star": self.kd_star, "kd_error": self.kd_error, "slope": self.slope,
                "bracket": list(self.bracket), "ended_by": self.ended_by,
                "proved": self.proved, "note": self.note, "method": self.method,
                "assumptions": self.assumptions,
                "evaluations": [e.to_dict() for e in self.evaluations]}

    def to_json(self):
        return json.dumps(self.to_dict(), default=float)

    def __str__(self):
        return (f"top transverse Lyapunov exponent reaches 0 at k_d = {self.kd_star:.6g} "
                f"+- {self.kd_error:.2g} (stable estimate at {self.bracket[0]:.6g}, not at "
                f"{self.bracket[1]:.6g}: {self.ended_by}); {_NOT_PROVED}")


def _stable(r):
    return bool(math.isfinite(r.exponent) and r.exponent + r.error < 0
                and not r.ratio >= _LEFT)


def _undecided(r):
    """On the S-symmetric motion with an exponent not beyond its error."""
    return bool(math.isfinite(r.exponent) and not abs(r.exponent) > r.error
                and not r.ratio >= _LEFT)


def lyapunov_boundary(start_kd, user="perfect", *, step=0.01, xtol=5e-4, max_steps=40,
                      frames=12000, extend=(), geom=None, **design):
    """The ``k_d`` where the top transverse Lyapunov exponent reaches 0.

    Parameters
    ----------
    start_kd : float
        In ``(0, 1)``, where the trajectory is transversely stable (the
        search steps down by ``step`` up to ``max_steps`` times if not).
    user : {"perfect", "human"}
    step : float
        Relative step in ``k_d`` upwards until the estimate is not stable, in
        ``(0, 0.2]``.
    xtol : float
        Relative width of the final bracket (bisection in ``ln g``), in
        ``(0, 0.05]``.
    max_steps : int
    frames : int
        Trajectory length of each evaluation (:func:`transverse_lyapunov`).
    extend : sequence of int
        Longer trajectory lengths, increasing, each above ``frames`` (e.g.
        ``(24000, 48000)``): an evaluation that is *undecided* (on the
        S-symmetric motion, ``|exponent| <= error``) is repeated at the next
        length until it is decided or the lengths run out, and the last one
        counts (the rule of the horizon; default none: every evaluation at
        ``frames``).  Near the zero the exponent is small and the window's
        error of a short trajectory reaches it (c_tau 0.6, 4 N, two frames,
        one tick: -0.0078 +- 1.9e-4 1/s at the bracket's stable end, the
        upper end undecided at 12 000 frames).
    geom : SineGeometry, optional
    **design
        Path keywords.

    Returns
    -------
    LyapunovBoundary
        Not proved.

    Raises
    ------
    ValueError
        For arguments out of range.
    ArithmeticError
        If no stable estimate is found within ``max_steps`` steps down, or no
        end within ``max_steps`` steps up.

    Notes
    -----
    A bisection on the sign of ``exponent + error`` (with the trajectory on
    the S-symmetric motion): the exponent's error moves the bracket by
    about ``error / slope`` in ``k_d``, and the bracket's stable end can sit
    below the exponent's zero where the error grows near it; ``kd_error``
    covers both (attribute).  The exponent is not monotone in ``k_d`` everywhere
    (the operator at c_tau 0.6, 4 N, 0.15 s, one frame, 300 N/m: -0.218,
    -0.188, -0.486 /s at 0.1895, 0.193, 0.196, where the motion passes a
    resonance), so the search steps by ``step`` and the bracket is the first
    end found going up, not proved to be the only one.
    """
    if not (0.0 < float(start_kd) < 1.0):
        raise ValueError(f"start_kd={start_kd!r} is outside (0, 1)")
    if not (0.0 < step <= 0.2):
        raise ValueError(f"step={step!r} is outside (0, 0.2]")
    if not (0.0 < xtol <= 0.05):
        raise ValueError(f"xtol={xtol!r} is outside (0, 0.05]")
    horizons = [int(frames)] + [int(f) for f in extend]
    if any(b <= a for a, b in zip(horizons, horizons[1:])):
        raise ValueError(f"extend={tuple(extend)!r} is not increasing above "
                         f"frames={frames!r}")
    ev = {}

    def at(kd):
        if kd not in ev:
            for f in horizons:
                r = transverse_lyapunov(kd, user, frames=f, geom=geom, **design)
                if not _undecided(r):
                    break
            ev[kd] = r
        return ev[kd]

    k = float(start_kd)
    for _ in range(max_steps):
        if _stable(at(k)):
            break
        k *= 1.0 - step
    else:
        raise ArithmeticError(f"no transversely stable estimate at or below k_d = "
                              f"{start_kd:.6g} in {max_steps} steps")
    lo, hi = k, None
    for _ in range(max_steps):
        kn = min(lo * (1.0 + step), 0.5 * (1.0 + lo))
        if _stable(at(kn)):
            lo = kn
        else:
            hi = kn
            break
    if hi is None:
        raise ArithmeticError(f"no end of the transversely stable estimates above k_d = "
                              f"{start_kd:.6g} in {max_steps} steps")
    while hi / lo - 1.0 > xtol:
        gl, gh = lo / (1 - lo), hi / (1 - hi)
        gm = math.sqrt(gl * gh)
        km = gm / (1 + gm)
        if _stable(at(km)):
            lo = km
        else:
            hi = km
    a, b = ev[lo], ev[hi]
    by_exp = not (math.isfinite(b.exponent) and b.exponent + b.error < 0)
    g = math.sqrt(lo / (1 - lo) * hi / (1 - hi))
    ks = g / (1 + g)
    # the exponent's zero by the line through the bracket's stable end and
    # the stable evaluation a step below it (the bracket's own ends are too
    # close for a slope: their difference is of the size of the errors)
    below = [kk for kk, r in ev.items() if _stable(r) and kk <= lo * (1 - 0.5 * step)]
    slope, kz = math.nan, math.nan
    if below:
        p = max(below)
        slope = (a.exponent - ev[p].exponent) / (lo - p)
        if slope > 0:
            kz = lo - a.exponent / slope
    if math.isfinite(kz):
        dk = max(hi - lo, abs(kz - ks)) + max(a.error, ev[p].error) / slope
        how = (f"bracket [{lo:.6g}, {hi:.6g}] ({a.exponent:+.3g} +- {a.error:.2g} 1/s at "
               f"{lo:.6g}, {b.exponent:+.3g} +- {b.error:.2g} at {hi:.6g}); the line through "
               f"{p:.6g} and {lo:.6g} (slope {slope:.4g} 1/s per unit k_d) reaches 0 at "
               f"{kz:.6g}; kd_error = max(bracket width, distance to that zero) + "
               f"error / slope")
    else:
        dk = hi - lo
        how = (f"bracket [{lo:.6g}, {hi:.6g}] ({a.exponent:+.3g} +- {a.error:.2g} 1/s at "
               f"{lo:.6g}, {b.exponent:+.3g} +- {b.error:.2g} at {hi:.6g}); no rising line "
               f"from a step below (slope {slope:.3g}): kd_error is the bracket's width")
    if not by_exp:
        how += (f"; NOTE the trajectory left the S-symmetric motion at {hi:.6g} (ratio "
                f"{b.ratio:.2g}) with a negative exponent: the exponent's zero is not "
                f"reached along it, the reading is the trajectory's departure")
    if len(horizons) > 1:
        longer = sorted({r.frames for r in ev.values() if r.frames != horizons[0]})
        span = (f"{frames} frames, undecided ones repeated at "
                f"{', '.join(str(f) for f in horizons[1:])} ("
                + (f"{sum(r.frames != horizons[0] for r in ev.values())} ended at "
                   f"{', '.join(str(f) for f in longer)}" if longer else "none needed")
                + f"; {sum(_undecided(r) for r in ev.values())} still undecided)")
    else:
        span = f"{frames} frames"
    note = (f"{how} (ratio {a.ratio:.2g} / {b.ratio:.2g}); {len(ev)} evaluations of "
            f"{span}; {_NOT_PROVED}")
    return LyapunovBoundary(kd_star=float(ks), kd_error=float(dk), slope=float(slope),
                            bracket=(float(lo), float(hi)),
                            ended_by="exponent" if by_exp else "left the motion",
                            evaluations=tuple(r for _k, r in sorted(ev.items())),
                            note=note)
