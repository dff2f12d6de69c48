r"""The end of the sine path's (or circle's) Floquet-stable window.

The search half of :mod:`analysis.orbit_floquet` (which holds the frame
map, the periodic orbit and its monodromy; the names here are importable
from there too): :func:`orbit_boundary` continues the orbit upwards in
``k_d`` from a start and reports how its stable window ends (module
docstring of :mod:`analysis.orbit_floquet`, "The boundary"), and the
sine-path wrappers around it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from analysis.orbit_floquet import (ORBIT_ASSUMPTIONS, ORBIT_METHOD, CircleGeometry,
                                    OrbitFloquet, SineGeometry, _Orbit)

__all__ = ["OrbitBoundary", "UnscaledFloquet", "orbit_boundary", "sine_orbit_boundary",
           "sine_primary_frames",
           "circle_orbit_boundary", "sine_orbit_check", "sine_orbit_boundary_unscaled"]


@dataclass(frozen=True)
class OrbitBoundary:
    """The end of the orbit's Floquet-stable window reached from a start.

    Attributes
    ----------
    kd_star, g_star : float
        ``kind == "crossing"``: the crossing of ``rho = 1`` (brentq in
        ``ln g``).  ``kind == "orbit lost"``: the last ``k_d`` at which the
        continued orbit was found (stable there).
    bracket : (float, float)
        ``"crossing"``: ``k_d`` values with ``ln rho < 0`` and ``> 0`` (the
        sign change that proves a crossing between them, module docstring).
        ``"orbit lost"``: the last ``k_d`` with a converged, stable orbit and
        the nearest one above it where Newton's continuation found none.
    log_rho_bracket : (float, float)
        ``ln rho`` at the bracket ends (nan where no orbit was found).
    at_star : OrbitFloquet
        The Floquet data at ``kd_star``.
    evaluations : int
    proved : str
        What the bracket proves.
    kind : {"crossing", "orbit lost"}
        How the stable window ends (module docstring, "The boundary").
    multiplier : complex
        The critical multiplier: the deflated monodromy's largest one at the
        crossing (``"crossing"``) or at the last stable point.
    bifurcation : str
        The reading from the argument of ``multiplier`` (of the half-period
        map, :func:`_multiplier_kind`): a complex pair (Neimark-Sacker),
        ``-1`` (symmetry-breaking pitchfork), ``+1`` (fold or a new
        S-periodic branch); or ``"periodic orbit not continued
        past kd (no S-periodic orbit of the curve scaled within 1/(2M) found;
        not a proof that none exists)"``.
    method, assumptions : str
    reference : str
        Which orbit: ``"nearest whole frame count"`` (the curve scaled by
        ``r``, ``|r - 1| <= 1/(2M)`` where it exists), or interpolated to
        ``r = 1`` between two whole counts (:class:`UnscaledFloquet`, the
        sine's readings where the nearest count's continuation lost the
        orbit; ``at_star`` is then an :class:`UnscaledFloquet`).
    lost_nearest : OrbitBoundary or None
        With the interpolated reference: the nearest count's reading that
        lost the orbit.
    """

    kd_star: float
    g_star: float
    bracket: tuple
    log_rho_bracket: tuple
    at_star: OrbitFloquet
    evaluations: int
    proved: str
    kind: str = "crossing"
    multiplier: complex = complex("nan")
    bifurcation: str = ""
    method: str = ORBIT_METHOD
    assumptions: str = ORBIT_ASSUMPTIONS
    reference: str = "nearest whole frame count"
    lost_nearest: object = None


def _multiplier_kind(mu):
    """The bifurcation a critical multiplier ``mu`` (|mu| ~ 1) of the
    half-period map ``S^-1 G^M`` signals (the full period's multiplier is
    ``mu^2``; a frame-level mode ``lambda`` of the straight stretches shows as
    ``mu = -lambda^M``, so the angle depends on ``M``)."""
    ang = abs(math.atan2(mu.imag, mu.real))
    if ang < 0.05:
        return ("+1 of the half-period map: fold, or a new S-periodic branch "
                "(pitchfork/transcritical)")
    if ang > math.pi - 0.05:
        return ("-1 of the half-period map: symmetry-breaking pitchfork (orbit of "
                "two half periods)")
    return (f"complex pair of the half-period map (angle {ang:.3g} rad): "
            f"Neimark-Sacker, a torus")


def orbit_boundary(geom, user="perfect", *, start_kd=None, frames=None, xtol=1e-5,
                   step=0.03, max_expand=40, lost_tol=2e-4, _orbit=None, **design):
    """Where the orbit's Floquet-stable window ends, searched from a start.

    Parameters
    ----------
    geom : SineGeometry or CircleGeometry
    user : {"perfect", "human"}
    start_kd : float, optional
        Where the search starts (default: the straight path's exact
        boundary, :func:`analysis.stability.stable_kd_intervals`).
    frames : int, optional
        As :func:`orbit_floquet`.
    xtol : float
        brentq's tolerance in ``ln g``.
    step : float
        Longest secant step in ``ln g`` (the first two points are
        ``step / 30`` either side of the start).
    max_expand : int
        Largest number of secant steps before a sign change is bracketed.
    lost_tol : float
        Where Newton's continuation finds no orbit at a secant point, the
        step is halved (in ``ln g``) from the last found orbit until an
        orbit with ``ln rho > 0`` brackets a crossing or the gap is below
        ``lost_tol``: then the window ends with ``kind = "orbit lost"``.
    **design
        Path keywords.

    Returns
    -------
    OrbitBoundary

    Raises
    ------
    ArithmeticError
        If no orbit is found at the start, the start is unstable with no
        stable point below it, or no end is found within ``max_expand``
        steps.

    Notes
    -----
    The search goes up in ``k_d`` from the start while the orbit is stable
    (secant steps on ``ln rho``, at most ``step``); a steep crossing (``rho``
    from below 0.1 to above 1e3 within 0.25 % in ``k_d``, e.g. the operator
    at c_tau 0.6 without latency) leaves Newton without an orbit at the
    secant point, and the halving finds the unstable side close enough to
    the crossing for Newton.  A window that ends with the orbit itself (no
    S-periodic orbit found past ``kd_star`` on the curve scaled within
    ``1/(2M)`` of the unscaled one: c_tau 0.6, 4 N, 1-2 frames of latency,
    where the offset is 13-17 % of the crest radius and the loop on the
    straight stretches is above its straight-path boundary) is reported as
    such, with what was and was not shown.
    """
    from scipy.optimize import brentq

    design = {k: v for k, v in design.items() if k != "k_d"}
    if start_kd is None:
        from analysis.stability import stable_kd_intervals

        s = stable_kd_intervals("path", user, **design)
        start_kd = s.intervals[0][1]
    orb = _Orbit(geom, user, design, frames) if _orbit is None else _orbit
    cache = {}

    def f(x):
        if x not in cache:
            g = math.exp(x)
            cache[x] = orb.solve(g / (1 + g))
        return cache[x].log_rho

    def tryf(x):
        try:
            return f(x)
        except (ArithmeticError, np.linalg.LinAlgError):
            return None

    def kd_of(x):
        return math.exp(x) / (1 + math.exp(x))

    x0 = math.log(start_kd / (1 - start_kd))
    # two points around the start, then secant steps (at most `step` long,
    # in ln g) until two evaluated points bracket a sign change; the orbit
    # is continued from the last solution, so the points stay close
    # (close to the start: where ln rho is steep, as at a crossing through
    # z = -1, 1 % in g past the boundary is already rho ~ 1e3)
    pts = []
    for x in (x0 - step / 30, x0 + step / 30):
        v = tryf(x)
        if v is not None:
            pts.append((x, v))
    if not pts or all(p[1] > 0 for p in pts):
        # unstable (or no orbit) at the start: step down to a stable orbit
        xd = x0 - step / 30
        for _ in range(max_expand):
            xd -= step
            v = tryf(xd)
            if v is not None:
                pts.append((xd, v))
                if v < 0:
                    break
        if not any(p[1] < 0 for p in pts):
            raise ArithmeticError(f"no stable periodic orbit found at or below k_d = "
                                  f"{start_kd:.6g}")
    lost = None
    for _ in range(max_expand):
        neg = [p for p in pts if p[1] < 0]
        lo = max(neg, key=lambda p: p[0])
        hi = min((p for p in pts if p[1] > 0 and p[0] > lo[0]), key=lambda p: p[0],
                 default=None)
        if hi is not None:
            break
        above = sorted(p for p in pts if p[0] >= lo[0])
        (xa, fa), (xb, fb) = (above[-2:] if len(above) >= 2 else
                              sorted(pts)[-2:] if len(pts) >= 2 else (lo, lo))
        if fb != fa and xb != xa:
            xn = xb - fb * (xb - xa) / (fb - fa)
        else:
            xn = xb + step
        # upwards from the last stable point, at most `step` beyond it
        xn = min(max(xn, lo[0] + step / 30), lo[0] + step)
        xn += step / 20
        v = tryf(xn)
        if v is not None:
            pts.append((xn, v))
            continue
        # no orbit at xn: halve from the last stable point
        xl, xh = lo[0], xn
        found = None
        while xh - xl > lost_tol:
            xm = 0.5 * (xl + xh)
            v = tryf(xm)
            if v is None:
                xh = xm
            elif v < 0:
                pts.append((xm, v))
                xl = xm
            else:
                pts.append((xm, v))
                found = xm
                break
        if found is None:
            lost = (xl, xh)
            break
    else:
        raise ArithmeticError(f"no end of the stable window found above k_d = "
                              f"{start_kd:.6g} in {max_expand} steps")
    if lost is not None:
        xl, xh = lost
        at = cache[xl]
        ka, kb = kd_of(xl), kd_of(xh)
        mu = complex(at.multipliers[0]) if len(at.multipliers) else complex("nan")
        reading = (f"periodic orbit not continued past k_d = {ka:.6g} (no S-periodic "
                   f"orbit of the curve scaled within 1/(2M) found by Newton's "
                   f"continuation at {kb:.6g}; not a proof that none exists); stable "
                   f"there: rho = {at.rho:.3g}, neutral multiplier {at.neutral:.6g}")
        proved = (f"ln rho = {at.log_rho:+.3e} at k_d = {ka:.9g} (orbit found, Newton "
                  f"residual {at.residual:.1e}); no orbit found at {kb:.9g}: the "
                  f"stable window of this orbit ends between (not proved: that no "
                  f"orbit exists above {ka:.9g}, stability between evaluated points)")
        return OrbitBoundary(kd_star=ka, g_star=math.exp(xl), bracket=(ka, kb),
                             log_rho_bracket=(at.log_rho, math.nan), at_star=at,
                             evaluations=len(cache), proved=proved, kind="orbit lost",
                             multiplier=mu, bifurcation=reading)
    (a, fa), (b, fb) = lo, hi
    try:
        xs = brentq(f, a, b, xtol=xtol)
    except (ArithmeticError, np.linalg.LinAlgError):
        # Newton failed inside the bracket (near a pitchfork the orbit's
        # Jacobian is nearly singular): the narrowest bracket among the
        # points evaluated, and its midpoint
        ok = sorted((x, v.log_rho) for x, v in cache.items() if a <= x <= b)
        a, fa = max(((x, v) for x, v in ok if v < 0), key=lambda p: p[0])
        b, fb = min(((x, v) for x, v in ok if v > 0 and x > a), key=lambda p: p[0])
        xs = 0.5 * (a + b)
    gs = math.exp(xs)
    try:
        at = orb.solve(gs / (1 + gs))
    except (ArithmeticError, np.linalg.LinAlgError):
        at = cache[a]
    ka, kb = kd_of(a), kd_of(b)
    mu = complex(at.multipliers[0]) if len(at.multipliers) else complex("nan")
    Ma, Mb = cache[a].frames, cache[b].frames
    proved = (f"ln rho = {fa:+.3e} at k_d = {ka:.9g} and {fb:+.3e} at {kb:.9g} (Newton "
              f"residuals <= 1e-7): a crossing lies between (intermediate values, "
              f"rho continuous in k_d"
              + ("" if Ma == Mb else
                 f"; NOTE the two ends have {Ma} and {Mb} frames a half wavelength, "
                 f"two scalings of the curve, so continuity is not established")
              + f"); not proved: uniqueness, stability below {ka:.9g} away from the "
              f"evaluated points")
    return OrbitBoundary(kd_star=gs / (1 + gs), g_star=gs, bracket=(ka, kb),
                         log_rho_bracket=(fa, fb), at_star=at,
                         evaluations=len(cache), proved=proved, kind="crossing",
                         multiplier=mu, bifurcation=_multiplier_kind(mu))


@dataclass(frozen=True)
class UnscaledFloquet:
    """Floquet data at ``r = 1``, interpolated between two whole counts.

    The orbit is ``S``-periodic only on the curve scaled by ``r`` so that
    half a wavelength takes ``M`` whole frames; where the offset is large the
    count moves with the scale itself (c_tau 0.6, 4 N, two frames, one tick,
    k_d 0.1403: ``M = 164`` gives ``r = 0.99293``, ``M = 165`` gives ``r =
    1.00820``, so no count has ``|r - 1| <= 1/(2M)`` and the nearest-count
    continuation toggles between them and loses the orbit).  Here both
    orbits are solved at the same ``k_d`` (each continued at its own fixed
    count) and ``ln rho`` is interpolated linearly in ``r`` to ``r = 1``.

    Attributes
    ----------
    k_d, rho, log_rho, exponent : float
        At ``r = 1`` (``exponent`` per second of the interpolated period).
    weight : float
        ``w`` in ``ln rho = (1 - w) ln rho_a + w ln rho_b``, in ``[0, 1]``.
    pair : (OrbitFloquet, OrbitFloquet)
        The orbits at ``M`` (``r_a <= 1``) and ``M + 1`` (``r_b > 1``).
    frames : float
        Frames a half wavelength at ``r = 1`` (interpolated, not whole).
    q : float
        1.0 (the unscaled curve).
    multipliers : ndarray
        The deflated multipliers of the orbit whose ``r`` is nearer 1.
    neutral : float
        The phase multiplier of the pair farther from 1.
    residual : float
        The larger Newton residual of the two.
    offset : ndarray
        The nearer orbit's camera errors along its frames (m).
    """

    k_d: float
    rho: float
    log_rho: float
    exponent: float
    weight: float
    pair: tuple
    frames: float
    q: float
    multipliers: np.ndarray
    neutral: float
    residual: float
    offset: np.ndarray


def _rescale(X0, q, qn, lay):
    """The similar state on the curve scaled by ``qn`` instead of ``q``
    (positions and errors scale with the curve)."""
    Xs = np.array(X0, dtype=float, copy=True)
    Xs[:2] *= qn / q
    for _a, _b, c in lay.ring:
        Xs[c] *= qn / q
    return Xs


#: Largest distance of the two whole counts interpolated between (one count
#: between them may have lost its orbit; farther apart the interpolation in r
#: is not a reading of the unscaled curve: c_tau 0.6, 4 N, one frame, k_d
#: 0.19, counts 155-165 lost and 154, 166 at r = 0.985, 1.062).
_PAIR_SPAN = 2


class _UnscaledOrbit:
    """``ln rho`` at ``r = 1`` from the orbits at the two whole counts
    ``M, M + 1`` whose scales bracket 1 (:class:`UnscaledFloquet`); each
    count's orbit is continued in ``k_d`` at that fixed count (its own
    branch check), and the pair moves by one count when a scale leaves the
    bracket (the new count seeded with the similar state of its neighbour)."""

    def __init__(self, geom, user, design, seed):
        self.geom, self.user, self.design = geom, user, design
        X0, q, kd = seed.guess
        M = seed.M
        self.orbs, self.dead = {}, set()
        self._seed(M, X0, q, kd, M)
        self.lo = M if q <= 1.0 else M - 1

    def _seed(self, M, X0, q, kd, M_from):
        o = _Orbit(self.geom, self.user, self.design, frames=M)
        qn = q * M / M_from
        o.guess = (_rescale(X0, q, qn, o.m.lay), qn, kd)
        o.branch = []
        self.orbs[M] = o
        return o

    def _orbit(self, M):
        o = self.orbs.get(M)
        if o is None or o.guess is None:
            near = min((m for m, v in self.orbs.items() if v.guess is not None),
                       key=lambda m: abs(m - M))
            X0, q, kd = self.orbs[near].guess
            o = self._seed(M, X0, q, kd, near)
        return o

    def _try(self, M, kd):
        if M in self.dead:
            return None
        try:
            return self._orbit(M).solve(kd)
        except (ArithmeticError, np.linalg.LinAlgError):
            # this count's branch ends here (its continuation at the fixed
            # phase condition fails: a fold of the phase-locked orbit, where
            # the phase multiplier leaves 1): the next count outwards
            self.dead.add(M)
            return None

    def _no_pair_left(self):
        """Are the ``_PAIR_SPAN`` counts above ``lo`` all without an orbit?
        Then no call can pair any more: the loop of :meth:`solve` tries an
        upper count ``hi`` only while ``hi - lo <= _PAIR_SPAN``; until an upper
        count has an orbit, ``lo`` is at most ``self.lo`` (it only steps
        down) and ``hi`` at least ``self.lo + 1``, so an upper count with an
        orbit is never reached; ``self.lo`` moves only after a pair, and
        ``dead`` only grows.  So every later call raises the same error,
        whatever its lower counts' Newton gives."""
        return all(self.lo + i in self.dead for i in range(1, _PAIR_SPAN + 1))

    def solve(self, kd):
        lo, hi = self.lo, self.lo + 1
        a = b = None
        if self._no_pair_left():
            # the raise below without the lower counts' continuations (their
            # outcome cannot change it, :meth:`_no_pair_left`): the failed
            # r = 1 continuation's step-down after an orbit lost (c_tau 0.6,
            # 4 N, one frame, one tick: counts 154 and 155 lost at the first
            # call, then 40 calls solving count 153 for nothing, 289 of the
            # search's 643 propagations)
            raise ArithmeticError(f"no two whole frame counts at most {_PAIR_SPAN} apart "
                                  f"with orbits bracket r = 1 at k_d = {kd:.6g}")
        for _ in range(12):
            if hi - lo > _PAIR_SPAN:
                break
            a = self._try(lo, kd) if a is None else a
            if a is None:
                lo -= 1
                continue
            b = self._try(hi, kd) if b is None else b
            if b is None:
                hi += 1
                continue
            if a.q > 1.0:               # both above 1: down by one
                hi, b, lo, a = lo, a, lo - 1, None
            elif b.q <= 1.0:            # both at or below 1: up by one
                lo, a, hi, b = hi, b, hi + 1, None
            else:
                break
        if a is None or b is None or a.q > 1.0 or b.q <= 1.0 or hi - lo > _PAIR_SPAN:
            raise ArithmeticError(f"no two whole frame counts at most {_PAIR_SPAN} apart "
                                  f"with orbits bracket r = 1 at k_d = {kd:.6g}")
        self.lo = lo
        w = (1.0 - a.q) / (b.q - a.q)
        lr = (1.0 - w) * a.log_rho + w * b.log_rho
        near = a if w <= 0.5 else b
        frames = lo + w * (hi - lo)
        m = self.orbs[lo].m
        per = frames * m.N * m.T
        far = max((a, b), key=lambda o: abs(o.neutral - 1.0))
        return UnscaledFloquet(k_d=float(kd), rho=math.exp(lr), log_rho=lr,
                               exponent=lr / per, weight=w,
                               pair=(a, b), frames=frames, q=1.0,
                               multipliers=near.multipliers, neutral=far.neutral,
                               residual=max(a.residual, b.residual), offset=near.offset)


_SEARCH_KEYS = ("start_kd", "frames", "xtol", "step", "max_expand", "lost_tol")


def _sine_search(geom, user, design, orb, **kw):
    """:func:`orbit_boundary` on the sine from ``orb`` (nearest whole count);
    where that continuation loses the orbit, continued again from its last
    stable point at ``r = 1`` (:class:`_UnscaledOrbit`) and that reading
    returned (its ``reference`` says so).  Returns ``(OrbitBoundary, the
    orbit object read)``."""
    b = orbit_boundary(geom, user, _orbit=orb, **kw, **design)
    if b.kind != "orbit lost" or orb.guess is None or orb.fixed_frames:
        return b, orb
    # the last stable orbit of the nearest-count continuation seeds the pair
    last = b.at_star
    orb.guess, orb.M = (last.state.copy(), last.q, last.k_d), last.frames
    try:
        pair = _UnscaledOrbit(geom, user, design, orb)
        u = orbit_boundary(geom, user, _orbit=pair, start_kd=last.k_d,
                           **{k: v for k, v in kw.items() if k != "start_kd"}, **design)
    except (ArithmeticError, np.linalg.LinAlgError) as exc:
        return replace(b, reference=f"nearest whole frame count (continuation at r = 1 "
                                    f"from k_d = {last.k_d:.6g} failed: {exc})"), orb
    return replace(u, reference=(
        f"interpolated to r = 1 between the whole frame counts M and M + 1 whose scales "
        f"bracket 1 (the nearest-count continuation lost the orbit above k_d = "
        f"{b.kd_star:.6g})"), lost_nearest=b), pair


def sine_primary_frames(user, k_ds, *, path=None, **design):
    """The primary orbit's frames a half wavelength on the unscaled sine.

    The orbit is solved at the lowest ``k_d`` (Newton from a forward run at
    a damped gain, where the simulator settles on it) and continued upwards
    through ``k_ds`` by :class:`_UnscaledOrbit` (each whole count at its
    fixed count, with the branch check), also past a crossing, where it is
    unstable.  Past a ``+1`` crossing a second S-periodic orbit can take
    over in the simulator; its half period differs (c_tau 0.3, 4 N, two
    frames: the simulator's 154.69 frames at k_d 0.0710 against the primary's
    about 154.1), so comparing the simulator's measured half period with this
    one tells which orbit the simulator settled on.

    Parameters
    ----------
    user : {"perfect", "human"}
    k_ds : sequence of float
        In ``(0, 1)``.
    path : models.tasks.SinePath, optional
    **design
        Path keywords.

    Returns
    -------
    list of UnscaledFloquet or None
        In the order of ``k_ds``; None where the orbit was not continued
        (from the first such ``k_d`` on).

    Notes
    -----
    The continuation steps from one ``k_d`` of the list to the next: past a
    ``+1`` crossing a step of 1.5 % is not continued where steps of 0.5 %
    are (c_tau 0.3, 4 N, two frames, no servo delay: 0.0706 to 0.07167),
    so pass intermediate values.
    """
    geom = SineGeometry() if path is None else SineGeometry(path.amplitude, path.wavelength)
    design = {k: v for k, v in design.items() if k != "k_d"}
    order = sorted(range(len(k_ds)), key=lambda i: k_ds[i])
    out = [None] * len(k_ds)
    orb = _Orbit(geom, user, design)
    try:
        orb.solve(float(k_ds[order[0]]))
        pair = _UnscaledOrbit(geom, user, design, orb)
    except (ArithmeticError, np.linalg.LinAlgError):
        return out
    for i in order:
        try:
            out[i] = pair.solve(float(k_ds[i]))
        except (ArithmeticError, np.linalg.LinAlgError):
            break
    return out


def sine_orbit_boundary(user="perfect", *, path=None, check_frames=False, **design):
    """The sine path's boundary from the simulator's periodic orbit.

    Parameters
    ----------
    user : {"perfect", "human"}
    path : models.tasks.SinePath, optional
        Its amplitude and wavelength (default the paper's).
    check_frames : bool
        Also solve at ``M - 1`` and ``M + 1`` frames (curve scaled to
        ``r`` about ``1 -/+ 1/M``): returns them as ``(kd(M-1), kd(M+1))``
        in a tuple with the result.
    **design
        Path keywords.

    Returns
    -------
    OrbitBoundary, or (OrbitBoundary, (float, float)) with ``check_frames``
    """
    geom = SineGeometry() if path is None else SineGeometry(path.amplitude, path.wavelength)
    search = {k: design.pop(k) for k in _SEARCH_KEYS if k in design}
    design.pop("k_d", None)
    if search.get("frames") is not None:
        b = orbit_boundary(geom, user, **search, **design)
    else:
        b = _sine_search(geom, user, design, _Orbit(geom, user, design), **search)[0]
    if not check_frames:
        return b
    M = b.at_star.frames
    side = tuple(orbit_boundary(geom, user, start_kd=b.kd_star, frames=M + dm,
                                **design).kd_star for dm in (-1, 1))
    return b, side


def circle_orbit_boundary(radius, user="perfect", **design):
    """The boundary on a circle (relative equilibrium, one frame a period)."""
    return orbit_boundary(CircleGeometry(float(radius)), user, **design)


def sine_orbit_check(user, g_ends, *, push_shift=0.0, path=None, **design):
    """The validation's check of one sine-path case (the simulator's orbit).

    Parameters
    ----------
    user : {"perfect", "human"}
    g_ends : sequence of float
        Gains ``g = k_d / (1 - k_d)`` at which to return the largest
        Floquet exponent (the simulator's bracket ends).
    push_shift : float
        ``ln`` shift of the boundary in ``g`` by the operator's push
        variation over the simulator's measured window
        (:func:`analysis.full_model.frozen_push_shift`; 0 for the perfect
        user): the orbit is solved at constant push, the boundary returned
        is ``g* exp(push_shift)`` and the exponents are those at ``g
        exp(-push_shift)``.
    path : models.tasks.SinePath, optional
    **design
        Path keywords.

    Returns
    -------
    kd_star : float
    exponents : ndarray
        1/s, at ``g_ends`` (nan where the orbit was not found there).
    boundary : OrbitBoundary
    """
    geom = SineGeometry() if path is None else SineGeometry(path.amplitude, path.wavelength)
    design = {k: v for k, v in design.items() if k != "k_d"}
    orb = _Orbit(geom, user, design)
    b, orb = _sine_search(geom, user, design, orb)
    exps = []
    for g in g_ends:
        ge = float(g) * math.exp(-push_shift)
        try:
            exps.append(orb.solve(ge / (1 + ge)).exponent)
        except (ArithmeticError, np.linalg.LinAlgError):
            # far past a steep crossing (rho ~ 1e3 and more) the orbit's
            # Newton iteration can stall: no exponent there (nan), never a guess
            exps.append(math.nan)
    gs = b.g_star * math.exp(push_shift)
    return gs / (1 + gs), np.array(exps), b


def sine_orbit_boundary_unscaled(user="perfect", *, path=None, **design):
    """The boundary on the unscaled sine, interpolated between whole frames.

    The orbit is periodic only on the curve scaled by ``r`` (``M`` whole
    frames a half wavelength, module docstring).  The boundary is a smooth
    function of the scale, so it is solved at the nearest count ``M`` and at
    the count on the other side of ``r = 1`` (``M - 1`` when ``r > 1``), and
    ``ln g*`` is interpolated linearly in ``r`` to ``r = 1``.  At the paper's
    design the two differ by 9e-6 (relative); at c_tau 0.3, 4 N and two frames
    of latency by 0.8 %, and the interpolation moves the nearest count's
    boundary by +0.16 %.

    Returns
    -------
    kd_star : float
        At ``r = 1``.
    nearest, other : OrbitBoundary
        At ``M`` and at the other count.
    """
    geom = SineGeometry() if path is None else SineGeometry(path.amplitude, path.wavelength)
    design = {k: v for k, v in design.items() if k != "k_d"}
    b = orbit_boundary(geom, user, **design)
    M, q = b.at_star.frames, b.at_star.q
    o = orbit_boundary(geom, user, start_kd=b.kd_star, frames=M - 1 if q > 1 else M + 1,
                       **design)
    q2 = o.at_star.q
    lg = math.log(b.g_star) + (1.0 - q) * (math.log(o.g_star) - math.log(b.g_star)) / (q2 - q)
    g = math.exp(lg)
    return g / (1 + g), b, o
