r"""Floquet (monodromy) stability of the path loop along a periodic curve.

Along a curve followed at constant speed the linearised fixture loop is
time-varying: the curvature under the tool, the turn of the normal since the
camera's sample and the forced offset change with the arc length.  For a
periodic curve (the paper's sine) or a closed one (a circle) the tick maps
repeat, and stability is decided by the spectral radius of their product
over one period, the monodromy matrix (Floquet's theorem for the discrete
periodic system).

This module linearises a *model* of the loop (first order in the turn,
quasi-static offset); :mod:`analysis.orbit_floquet` linearises the
simulator's own frame map about its own periodic orbit (exact for the
simulator, no quasi-static offset, no dropped terms) and is the reference
of the full-simulator validation.  At the paper's design the two boundaries
are 0.191959 and 0.1919634 (perfect user); at the largest turns this
model misses by up to 8.6 % (``paper_figs/README.md``).

The linearisation
-----------------
The tick map of tick ``k`` is the one of :mod:`analysis.curvature` (the law
linearised on a circle: the fixture's correction through
``d e'/d epsilon``, the turn feedback through ``-V kappa e`` and the speed
feedback through ``d sigma'/d epsilon``, the camera-measured tangent ``L``
frames old and held for a frame, the command ``d`` ticks late), with the
frozen curvature replaced by the curve's:

* the turn of the normal from the sample to the application tick is exact,
  ``Delta_k(u) = theta(sigma(k + u)) - theta(sigma(k - A_k))`` (tangent
  angle ``theta`` of the curve, tick ``k`` of the period, ``u`` in the tick,
  age ``A_k = d + L N + i``);
* the turn feedback of tick ``m`` is weighted by the curvature
  ``kappa(sigma(m + 1/2))`` under the tool at that tick;
* the forced offset ``epsilon_0`` of tick ``k`` is the frozen offset
  (:func:`analysis.curvature` section 1) at the mean curvature of its age
  window, ``mean_u Delta_k(u) / (A_k + 1/2)`` per tick: quasi-static in the
  offset, exact in the turn.

Signs: curvature, turn and offset are signed (error positive to the right of
the direction of travel); the tick maps are even under the reflection
``(kappa, Delta, epsilon) -> -(kappa, Delta, epsilon)``, so the sine's maps
repeat every half wavelength (where ``kappa`` changes sign).

The period is rounded to whole camera frames, ``M = N round(P / (N T))``
ticks with ``P = period / (c F)``; the arc is then sampled at the speed
``period / (M T)`` (``speed_ratio`` in the result, within ``N / (2 P/T)``
of 1).  Together with the frame clock the linearisation is then exactly
``M``-periodic.

The neutral phase mode
----------------------
A perturbation along the path (the tool ahead or behind its nominal arc
position) is the along-path shift symmetry: on a curve followed at constant
speed it neither grows nor decays, a Floquet multiplier at exactly 1.  The
model carries the along-track coordinate only through its *increments*
(the closest point's speed perturbations since the sample, which turn the
normal), never its absolute value: the shift mode is projected out by
construction, not thresholded away.  :func:`augmented_monodromy` adds the
absolute along-track offset ``delta sigma`` as explicit states; on a curve
of constant curvature (the circle, where the shift symmetry is exact) its
monodromy has one multiplier exactly 1 with eigenvector ``delta e = 0,
delta sigma = const`` (the symmetry's mode), and its other multipliers are
those of the reduced map (the tests check both).  On the sine the model
neglects the coupling of the absolute ``delta sigma`` through ``d kappa /
d sigma`` (the orbit's phase along a varying curvature).

The crossing search
-------------------
``periodic_stable_kd_intervals`` scans ``ln g`` (``g = k_d / (1 - k_d)``)
on a dense grid, evaluates the monodromy's spectral radius exactly
(eigenvalues of the ``M``-tick product) at each point and locates every
change of ``rho - 1`` by :func:`scipy.optimize.brentq` (to ``1e-10`` in
``ln g``).  This is a grid search, not a proof: a stable piece or gap
narrower than the grid spacing can be missed, and the result says so
(``certified=False``, ``resolution``).

Assumptions (stated in every result): the perfect user pushes along the
held tangent, the canonical operator along the true tangent with his
correction on the true error (as :mod:`analysis.curvature`); the second-
order terms of :mod:`analysis.curvature` are dropped; the forced offset is
quasi-static; the arc position is sampled at the nominal speed ``c F``.

Examples
--------
>>> from models.params import paper_design
>>> d = paper_design("path", "perfect")
>>> V, T = d["c"] * d["force"], d["servo_period"]
>>> circle = circle_curve(1 / 281.96, period=370 * V * T)   # 37 whole frames
>>> r = periodic_stable_kd_intervals(circle, "perfect", points=16, **d)
>>> print(f"{r.intervals[0][1]:.6f}")   # frozen_curvature_boundary(281.96): 0.195684
0.195684
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from analysis.curvature import (_GAUSS, _RATE_N_DN, _parse, _rates, _rates_true_push,
                                _g_straight, tick_ages)

__all__ = ["PeriodicCurve", "FloquetResult", "circle_curve", "sine_curve",
           "periodic_monodromy", "augmented_monodromy", "floquet_exponent",
           "periodic_stable_kd_intervals", "sine_floquet_boundary", "sine_floquet_check",
           "METHOD",
           "ASSUMPTIONS"]

METHOD = ("Floquet: spectral radius of the tick-level monodromy over one period "
          "(whole camera frames); dense grid in ln g, brentq on rho - 1 (not certified)")
ASSUMPTIONS = ("linearisation of analysis.curvature with the curve's exact turn since "
               "the camera sample and the local curvature per tick; forced offset "
               "quasi-static (frozen at the age window's mean curvature); second-order "
               "terms dropped; along-track shift mode projected out (increments only); "
               "arc sampled at the nominal speed c F, period rounded to whole frames")


@dataclass(frozen=True)
class PeriodicCurve:
    """A planar curve in arc length, periodic in its tick maps.

    Attributes
    ----------
    theta : callable
        Tangent angle ``theta(sigma)`` (rad) of arc length ``sigma`` (m),
        vectorised, continuous (unwrapped).
    curvature : callable
        Signed curvature ``kappa(sigma) = d theta / d sigma`` (1/m).
    period : float
        Arc length after which the tick maps repeat (m).
    name : str
    """

    theta: object
    curvature: object
    period: float
    name: str = "curve"


def circle_curve(radius, *, period=None):
    """A circle of radius ``radius`` (m); constant curvature ``1/radius``.

    ``period`` (m, default the circumference) only sets the product length:
    the circle's tick maps are the same at every tick.
    """
    r = float(radius)
    if not (r > 0 and math.isfinite(r)):
        raise ValueError(f"radius={radius!r} is outside (0, inf) m")
    per = 2 * math.pi * r if period is None else float(period)
    if not (per > 0 and math.isfinite(per)):
        raise ValueError(f"period={period!r} is outside (0, inf) m")
    return PeriodicCurve(theta=lambda s: np.asarray(s, float) / r,
                         curvature=lambda s: np.full(np.shape(s), 1.0 / r),
                         period=per, name=f"circle r={r:g} m")


def sine_curve(path=None, *, n_table=8001):
    """The sine path ``y = A sin(k x)`` in arc length (period: half a wavelength).

    Parameters
    ----------
    path : models.tasks.SinePath, optional
        Default the paper's (35 mm, 70 mm).
    n_table : int
        Points of the ``x(sigma)`` table per half wavelength (cubic
        interpolation of the closed-form arc length).
    """
    from scipy.interpolate import CubicSpline

    from models.tasks import SinePath

    path = SinePath() if path is None else path
    A, k, lam = path.amplitude, path.wavenumber, path.wavelength
    xs = np.linspace(0.0, lam, 2 * int(n_table) - 1)
    sig = np.asarray(path.arc_length(0.0, xs), float)
    x_of = CubicSpline(sig, xs)
    total = float(sig[-1])

    def _x(s):
        s = np.asarray(s, float)
        q = np.floor(s / total)
        return x_of(s - q * total) + q * lam

    def theta(s):
        return np.arctan(A * k * np.cos(k * _x(s)))

    def curvature(s):
        x = _x(s)
        slope = A * k * np.cos(k * x)
        return -A * k * k * np.sin(k * x) / (1.0 + slope * slope) ** 1.5

    return PeriodicCurve(theta=theta, curvature=curvature, period=0.5 * total,
                         name=f"sine A={A:g} m, lambda={lam:g} m")


class _Periodic:
    """Per-tick coefficients of the periodic linearisation (one design)."""

    def __init__(self, curve, user, design):
        p, ct, T, N, d, L, Kh, dh = _parse(user, design)
        self.p, self.ct, self.T, self.N, self.d, self.L, self.dh = p, ct, T, N, d, L, dh
        self.V = p["c"] * p["force"]
        self.s = p["error_scale"]
        self.h = p["c"] * ct * Kh
        self.rates = _rates_true_push if user == "human" else _rates
        self.ages = tick_ages(d, N, L)
        P = float(curve.period) / (self.V * T)            # ticks per period
        self.M = N * max(1, int(round(P / N)))
        self.speed_ratio = float(curve.period) / (self.M * T) / self.V
        self.curve = curve
        M, ages = self.M, self.ages
        k = np.arange(M)
        self.i = (k - d) % N
        self.A = ages[self.i]
        self.H = max(2 * int(ages[-1]) + 1, d + dh) + 1
        step = float(curve.period) / M                     # arc per tick
        u = 0.5 * (_GAUSS[0] + 1.0)
        self.w8 = 0.5 * _GAUSS[1]
        th_now = curve.theta(step * (k[:, None] + u[None, :]))
        th_smp = curve.theta(step * (k - self.A))
        self.delta = th_now - th_smp[:, None]              # (M, 8) rad
        self.kappa = np.asarray(curve.curvature(step * (k + 0.5)), float)
        # mean turn rate of the age window (rad per tick) -> frozen offset
        self.alpha = (self.delta @ self.w8) / (self.A + 0.5)
        self._eps_cache = {}

    def _eps0(self, g):
        """Quasi-static forced offset per tick (vectorised bisection)."""
        key = None if self.h == 0.0 else float(g)
        if key in self._eps_cache:
            return self._eps_cache[key]
        a_unit = self.V * (1.0 - self.ct) * self.s
        hoa = 0.0 if self.h == 0.0 else self.h / (a_unit * g)
        # the offset is a smooth odd function of the turn rate alpha: solved on
        # 129 nodes of |alpha| and interpolated (cubic spline; the circle's
        # single alpha is a node)
        amax = float(np.max(np.abs(self.alpha)))
        al = np.linspace(0.0, amax, 129) if amax > 0 else np.zeros(1)
        u = 0.5 * (_GAUSS[0] + 1.0)
        dl = al[:, None, None] * (self.ages[None, :, None] + u[None, None, :])  # (M,N,8)
        if np.any(dl >= 0.5 * math.pi):
            raise ValueError("the normal turns by pi/2 or more within the loop delay: "
                             "no steady offset, no linearisation")

        rates2 = _RATE_N_DN[self.rates]   # n and dn/deps only: the same numbers

        def f(eps):
            _n, dn = rates2(eps[:, None, None], dl, self.ct)
            return ((_n @ self.w8).mean(axis=1) - hoa * (1.0 - self.ct) * eps,
                    (dn @ self.w8).mean(axis=1) - hoa * (1.0 - self.ct))

        # the frame-mean rate decreases in eps on [0, 1] where an offset exists:
        # safeguarded Newton (bisection step when Newton leaves the bracket)
        lo, hi = np.zeros_like(al), np.ones_like(al)
        if np.any(f(hi)[0] >= 0.0):
            raise ValueError("the law's correction (at most at epsilon = 1) is below "
                             "the outward drift of the held tangent: no steady offset")
        x = np.zeros_like(al)
        for _ in range(100):
            fx, dfx = f(x)
            pos = fx > 0.0
            lo, hi = np.where(pos, x, lo), np.where(pos, hi, x)
            with np.errstate(divide="ignore", invalid="ignore"):
                xn = x - fx / dfx
            bad = ~((xn > lo) & (xn < hi))
            xn = np.where(bad, 0.5 * (lo + hi), xn)
            done = np.max(np.abs(xn - x)) < 1e-13
            x = xn
            if done:
                break
        if amax > 0:
            from scipy.interpolate import CubicSpline

            a = np.abs(self.alpha)
            eps = np.sign(self.alpha) * np.where(a == amax, x[-1], CubicSpline(al, x)(a))
        else:
            eps = np.zeros_like(self.alpha)
        self._eps_cache[key] = eps
        return eps

    def _tick_rates(self, g):
        """``(dn_de, dn_dd, w)`` (M,) of :attr:`rates` at each tick's
        quasi-static offset (:meth:`_eps0` at gain ``g``), averaged over the
        tick's eight Gauss nodes of the turn ``delta``."""
        eps0 = self._eps0(g)
        _, dn_de, dn_dd, w = self.rates(eps0[:, None], self.delta, self.ct)
        return dn_de @ self.w8, dn_dd @ self.w8, w @ self.w8

    def rows(self, g):
        """Rows ``r_k`` (M, H): ``e[k+1] = e[k] + r_k . (e[k], ..., e[k-H+1])``."""
        M, H, T, V = self.M, self.H, self.T, self.V
        gs = g * self.s
        dn_de, dn_dd, w = self._tick_rates(g)
        R = np.zeros((M, H))
        ks = np.arange(M)
        R[ks, self.A] += T * V * dn_de * gs
        for j in range(int(self.A.max()) + 1):
            act = self.A >= j
            wt = 0.5 if j == 0 else 1.0
            m = (ks - j) % M                      # tick of the turn increment
            km = self.kappa[m]
            c = T * V * dn_dd * km * T * wt
            R[act, j] += (c * (-V * km))[act]
            R[ks[act], (j + self.A[m])[act]] += (c * V * w[m] * gs)[act]
        if self.h:
            R[:, self.d + self.dh] -= T * self.h
        return R

    def monodromy(self, g):
        """``(Phi / exp(log_scale), log_scale)``: the product, rescaled every
        64 ticks to unit max norm (no overflow over long periods).

        A tick's map is a companion matrix: the new top row ``r @ Phi +
        Phi[0]`` over the old rows shifted down.  The rows live in one
        buffer, each new top row written above the current block (a
        C-contiguous view of ``H`` rows, as the stacked matrix was), and the
        block moved back to the buffer's end at each rescaling, every 64
        ticks: the same products on the same row layout, without a new
        matrix a tick."""
        H = self.H
        buf = np.empty((H + 64, H))
        top = 64
        buf[top:] = np.eye(H)
        log_scale = 0.0
        for k, r in enumerate(self.rows(g)):
            Phi = buf[top:top + H]
            np.add(r @ Phi, Phi[0], out=buf[top - 1])
            top -= 1
            if k % 64 == 63:
                Phi = buf[top:top + H]
                sc = float(np.max(np.abs(Phi)))
                Phi /= sc
                log_scale += math.log(sc)
                buf[64:] = Phi.copy()
                top = 64
        return buf[top:top + H].copy(), log_scale

    def log_rho(self, g):
        """``ln`` of the monodromy's spectral radius (per period)."""
        Phi, ls = self.monodromy(g)
        return float(np.log(np.max(np.abs(np.linalg.eigvals(Phi))))) + ls


def periodic_monodromy(curve, g, user="perfect", **design):
    """Monodromy matrix of the path loop over one period of ``curve``.

    Parameters
    ----------
    curve : PeriodicCurve
        E.g. :func:`sine_curve`, :func:`circle_curve`.
    g : float
        Loop-gain factor ``k_d / (1 - k_d)`` (> 0).
    user : {"perfect", "human"}
    **design
        The path keywords of :func:`models.params.paper_design`.

    Returns
    -------
    Phi : ndarray, shape (H, H)
        Product of the ``M`` tick maps on the error history (module notes).
    M : int
        Ticks per period.
    speed_ratio : float
        Arc sampling speed over ``c F``.
    """
    m = _Periodic(curve, user, design)
    Phi, ls = m.monodromy(float(g))
    return Phi * math.exp(ls), m.M, m.speed_ratio


def floquet_exponent(curve, g, user="perfect", **design):
    """Largest Floquet exponent ``ln rho(Phi) / (M T)`` (1/s) at ``g``."""
    m = _Periodic(curve, user, design)
    return m.log_rho(float(g)) / (m.M * m.T)


def augmented_monodromy(curve, g, user="perfect", **design):
    """Monodromy with the absolute along-track offset as explicit states.

    State ``(delta e[k..k-H+1], delta sigma[k..k-H+1])``.  The turn since
    the sample is written ``kappa_k delta sigma_k - kappa_{k-A} delta
    sigma_{k-A}`` plus the closest point's speed perturbations inside the
    tick, i.e. with the absolute ``delta sigma``; on a constant curvature it
    equals the reduced model's sum of increments, and the shift ``delta
    sigma = const`` is an exact mode with multiplier 1.

    Returns
    -------
    Phi : ndarray, shape (2 H, 2 H)
    """
    m = _Periodic(curve, user, design)
    M, H, T, V = m.M, m.H, m.T, m.V
    gs = g * m.s
    dn_de, dn_dd, w = m._tick_rates(g)
    Phi = np.eye(2 * H)
    for k in range(M):
        A = int(m.A[k])
        km = m.kappa[k]
        ks = m.kappa[(k - A) % M]
        re = np.zeros(2 * H)
        rs = np.zeros(2 * H)
        # speed perturbation of tick k: -V kappa e + V w g s e_sample
        rs[0] += T * (-V * km)
        rs[A] += T * V * w[k] * gs
        re[A] += T * V * dn_de[k] * gs
        # turn: kappa_k dsigma_k - kappa_{k-A} dsigma_{k-A} + half tick's increment
        re[H + 0] += T * V * dn_dd[k] * km
        re[H + A] -= T * V * dn_dd[k] * ks
        re += T * V * dn_dd[k] * km * 0.5 * rs
        if m.h:
            re[m.d + m.dh] -= T * m.h
        top_e = re @ Phi + Phi[0]
        top_s = rs @ Phi + Phi[H]
        Phi = np.vstack([top_e, Phi[:H - 1], top_s, Phi[H:2 * H - 1]])
    return Phi


@dataclass(frozen=True)
class FloquetResult:
    """Floquet boundary of one design on one curve.

    Attributes
    ----------
    kd_star, g_star : float
        Upper end of the stable piece containing ``k_d = 0+`` (nan if the
        grid found none, or none below ``k_d = 1``).
    g_star_straight : float
        The straight path's (canonical model) ``g*``.
    log_shift : float
        ``ln(g* / g*_straight)``.
    stable_set : analysis.stability.StableSet
    ticks_per_period : int
    speed_ratio : float
    method, assumptions : str
    """

    kd_star: float
    g_star: float
    g_star_straight: float
    log_shift: float
    stable_set: object
    ticks_per_period: int
    speed_ratio: float
    method: str = METHOD
    assumptions: str = ASSUMPTIONS


def periodic_stable_kd_intervals(curve, user="perfect", *, g_bounds=None, points=48,
                                 **design):
    """Stable ``k_d`` pieces of the path loop along a periodic curve (Floquet).

    Parameters
    ----------
    curve : PeriodicCurve
    user : {"perfect", "human"}
    g_bounds : (float, float), optional
        Range of ``g = k_d / (1 - k_d)`` scanned; default ``[g0 / 100, 4 g0]``
        around the straight path's boundary ``g0``.
    points : int
        Grid points in ``ln g`` (>= 8).
    **design
        The path keywords of :func:`models.params.paper_design` (``k_d``
        ignored).

    Returns
    -------
    analysis.stability.StableSet
        ``method="floquet grid+brentq"``, ``certified=False``,
        ``searched`` the scanned ``k_d`` range, ``resolution`` the grid's
        ``ln g`` spacing, ``note`` the method and assumptions, ``design``
        with ``ticks_per_period`` and ``speed_ratio``.
    """
    from scipy.optimize import brentq

    from analysis.stability import StableSet

    if int(points) != points or points < 8:
        raise ValueError(f"points={points!r} is outside [8, inf) (whole)")
    design = {k: v for k, v in design.items() if k != "k_d"}
    m = _Periodic(curve, user, design)
    if g_bounds is None:
        g0 = _g_straight(user, dict(m.p))
        g_bounds = (g0 / 100.0, g0 * 4.0)
    glo, ghi = float(g_bounds[0]), float(g_bounds[1])
    if not (0 < glo < ghi < math.inf):
        raise ValueError(f"g_bounds={g_bounds!r} must satisfy 0 < lo < hi < inf")

    def lr(x):
        return m.log_rho(math.exp(x))

    xs = np.linspace(math.log(glo), math.log(ghi), int(points))
    vals = np.array([lr(x) for x in xs])
    roots = []
    for a, b, fa, fb in zip(xs[:-1], xs[1:], vals[:-1], vals[1:]):
        if (fa < 0) != (fb < 0):
            roots.append(brentq(lr, a, b, xtol=1e-10))
    # pieces where log rho < 0
    edges = [xs[0]] + roots + [xs[-1]]
    pieces = []
    for a, b in zip(edges[:-1], edges[1:]):
        if lr(0.5 * (a + b)) < 0:
            pieces.append((math.exp(a) / (1 + math.exp(a)), math.exp(b) / (1 + math.exp(b))))
    kd_lo, kd_hi = glo / (1 + glo), ghi / (1 + ghi)
    note = (f"{METHOD}. Assumptions: {ASSUMPTIONS}. Curve: {curve.name}; "
            f"{m.M} ticks per period, speed ratio {m.speed_ratio:.6f}. Pieces are "
            f"those of the scanned range [{kd_lo:.6g}, {kd_hi:.6g}] only; ends of the "
            "range are grid ends, not crossings.")
    return StableSet(
        parameter="k_d", intervals=tuple(pieces), method="floquet grid+brentq",
        tolerance=1e-10, bounds=(kd_lo, kd_hi), dt=m.T,
        design={"task": "path", "user": user, "curve": curve.name, **m.p,
                "ticks_per_period": m.M, "speed_ratio": m.speed_ratio},
        grid_size=int(points), certified=False, searched=(kd_lo, kd_hi),
        resolution=float(xs[1] - xs[0]), note=note)


def sine_floquet_boundary(user="perfect", *, path=None, points=24, **design):
    """Floquet boundary of the sine path (first stable piece's upper end).

    Parameters
    ----------
    user : {"perfect", "human"}
    path : models.tasks.SinePath, optional
    points : int
        Grid points in ``ln g`` over ``[g0/4, 4 g0]``.
    **design
        The path keywords of :func:`models.params.paper_design`.

    Returns
    -------
    FloquetResult
    """
    design = {k: v for k, v in design.items() if k != "k_d"}
    curve = sine_curve(path)
    p = _parse(user, design)[0]
    g0 = _g_straight(user, dict(p))
    ss = periodic_stable_kd_intervals(curve, user, points=points,
                                      g_bounds=(g0 / 4, g0 * 4), **design)
    kd = math.nan
    if ss.intervals and ss.intervals[0][0] <= ss.searched[0] + 1e-12 \
            and ss.intervals[0][1] < ss.searched[1] - 1e-12:
        kd = ss.intervals[0][1]
    g = kd / (1 - kd) if math.isfinite(kd) else math.nan
    return FloquetResult(
        kd_star=kd, g_star=g, g_star_straight=g0,
        log_shift=math.log(g / g0) if math.isfinite(g) else math.nan,
        stable_set=ss, ticks_per_period=ss.design["ticks_per_period"],
        speed_ratio=ss.design["speed_ratio"])


def sine_floquet_check(user, g_ends, *, path=None, points=8, span=1.5, **design):
    """Floquet boundary and exponents at given gains (the validation's check).

    Parameters
    ----------
    user : {"perfect", "human"}
    g_ends : sequence of float
        Gains ``g`` at which to return the largest Floquet exponent (the
        simulator's bracket ends).
    path : models.tasks.SinePath, optional
    points : int
        Grid points in ``ln g`` over ``[g0 / span, g0 span]`` (``g0`` the
        straight path's boundary).
    span : float
        Half-width factor of the scanned range (> 1).
    **design
        The path keywords of :func:`models.params.paper_design`.

    Returns
    -------
    kd_star : float
        Upper end of the first stable piece (nan if it is not inside the
        scanned range).
    exponents : ndarray
        ``ln rho / (M T)`` (1/s) at ``g_ends``.
    """
    from scipy.optimize import brentq

    if not span > 1.0:
        raise ValueError(f"span={span!r} is outside (1, inf)")
    design = {k: v for k, v in design.items() if k != "k_d"}
    m = _Periodic(sine_curve(path), user, design)
    per = m.M * m.T
    exps = np.array([m.log_rho(float(g)) / per for g in g_ends])
    g0 = _g_straight(user, dict(m.p))
    xs = np.linspace(math.log(g0 / span), math.log(g0 * span), int(points))

    def lr(x):
        return m.log_rho(math.exp(x))

    kd = math.nan
    prev = lr(xs[0])
    if prev < 0:
        for a, b in zip(xs[:-1], xs[1:]):
            cur = lr(b)
            if cur >= 0:
                g = math.exp(brentq(lr, a, b, xtol=1e-10))
                kd = g / (1 + g)
                break
    return kd, exps
