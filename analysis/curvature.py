r"""Frozen-curvature linear model of the path fixture: what a bend does.

The canonical linear model (:mod:`symbolic.plants`) follows a straight
reference: the normal along which the error is measured does not turn.  On a
curved path it does.  The camera's sample (tangent ``t_m``, normal ``n_m``
and error ``e_m``, eq. 17) is ``L`` frames old and held for a frame, and the
command reaches the robot ``d`` ticks later; meanwhile the closest point has
moved on by the speed ``V = c F`` times that age, and the normal has turned by

.. math::

    \Delta = \kappa\, V\, T \left(A + \tfrac12\right), \qquad
    A = d + L N + i \quad (\text{tick } i \text{ of the frame}),

curvature times speed times loop delay (0.12 rad on the mean age at the sine's
crests at the paper's 2 N; the cone's rotating error frame of
:mod:`symbolic.derive` is the same mechanism with ``kappa V = c F``).  This
module linearises the fixture law exactly on a circle of curvature ``kappa``
(the *frozen* curvature) and returns the stability boundary in ``k_d``.

The law on a circle
-------------------
With ``f = F t_m`` (the perfect user pushes along the held tangent),
``epsilon = g s e_m`` (``g = k_d / (1 - k_d)``, ``e_m`` positive away from the
centre) and eqs. (8), (11) written out, the velocity is
``v = V (a_t t_m + a_r n_m)`` with

.. math::

    a_t = \frac{1 + c_\tau \epsilon^2}{1 + \epsilon^2}, \qquad
    a_r = -\frac{(1 - c_\tau)\epsilon}{1 + \epsilon^2},

and on the circle the error rate and the closest point's speed are exact:

.. math::

    \dot e = V \left(a_t \sin\Delta + a_r \cos\Delta\right), \qquad
    \dot\sigma = \frac{V (a_t \cos\Delta - a_r \sin\Delta)}{1 + \kappa e} .

Three first-order effects follow (none exists on the straight path):

1. **Forced offset.**  The push along the old tangent carries the tool
   outwards at ``V sin(Delta)``; the fixture balances it at
   ``epsilon_0 ~ tan(Delta) / (1 - c_tau)`` (solved exactly over the frame),
   where the law's slope in ``epsilon`` is below its small-error value
   (the saturation of :mod:`symbolic.derive`, section 4), and the correction
   is seen through ``cos(Delta)``: the per-tick input factor ``k_i``.
2. **Turn feedback.**  A larger error slows the closest point
   (``-V kappa e``) and so the turn: ``d Delta`` enters ``e'`` with
   ``V d(e'/V)/d Delta``.
3. **Speed feedback.**  The correction takes speed from the tangent
   (``d a_t / d epsilon``), which also changes the turn.

:func:`frozen_curvature_boundary` builds the tick map of the perturbation on
the error history (exact in the linearisation; the ``N``-tick frame product
is the monodromy matrix) and bisects the smallest ``g`` at which its spectral
radius reaches 1.  At ``kappa = 0`` it is the canonical model, by an
independent construction (tick level, no sympy): the tests check it
against :func:`analysis.stability.stable_kd_intervals` to 1e-9.

On the sine
-----------
The sine's curvature varies along it (0 at the zero crossings,
``A k^2`` = 282 /m at the crests).  :func:`sine_curvature_shift` averages the
frozen growth rate ``ln rho(g, kappa(sigma))`` per frame uniformly over a
half wavelength (constant speed: uniform in arc length, the average the
validation's whole-curvature-period windows take) and returns the ``g`` at
which the average vanishes: a quasi-static prediction of the sine's
boundary, to compare with the full simulator's twin runs
(``paper_figs/validation_full.csv``).  It neglects the loop's memory against
the time the curvature takes to change (the crest region, curvature above
half its peak, spans 5.8 mm of arc: 0.73 s at 8 mm/s, against time
constants of 0.05-0.1 s), and the second-order terms (the product of the
per-tick normal rate and the turn perturbation, and the law's curvature in
``epsilon`` beyond its slope), which grow with the forced offset: at
``epsilon_0`` = 0.6 (``c_tau`` = 0.6, 2 N, two frames of latency) the
prediction is a third of the simulated shift.

Scope: the perfect user (pushes along the held ``D``, as in the paper's
autonomous mode) and the canonical operator of the simulator
(``HumanModel.canonical()``: pushes along the *true* tangent, corrective
force ``-K_h e`` on the true error, ``d_h`` ticks old, along the current
normal).  The canonical operator's push is not along ``D``, so the law is
written out numerically for him (:func:`_law_true_push`) and differentiated
by central differences; the forced offset is then about ``sin(Delta)``
instead of ``tan(Delta) / (1 - c_tau)``.  The operator who reacts to the
displayed (held) error is not modelled.

Examples
--------
>>> from models.params import paper_design
>>> d = paper_design("path", "perfect")
>>> b0 = frozen_curvature_boundary(0.0, "perfect", **d)
>>> print(f"{b0.kd_star:.6f}")
0.191743
>>> b = frozen_curvature_boundary(281.96, "perfect", **d)   # the sine's crest
>>> print(f"{b.mean_turn_rad:.3f} rad, ln(g*/g*_0) = {b.log_shift:+.4f}")
0.120 rad, ln(g*/g*_0) = +0.0252
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FrozenCurvatureBoundary", "SineCurvatureShift", "frozen_curvature_boundary",
           "sine_curvature_shift", "tick_ages", "FrozenCurvatureBounds",
           "frozen_curvature_bounds", "curve_curvature", "FROZEN_BOUNDS_METHOD",
           "FROZEN_BOUNDS_ASSUMPTIONS"]

_GAUSS = np.polynomial.legendre.leggauss(8)
#: The three first-order effects of the module notes.
_TERMS = ("offset", "turn", "speed")
_KEYS = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
         "sensor_latency", "human_gain", "human_delay", "error_scale")


def _ticks(x, T, name):
    n = x / T
    r = round(n)
    if not (r >= 0 and abs(n - r) < 1e-9 * max(1.0, n)):
        raise ValueError(f"{name}={x:g} s is not a whole number (>= 0) of servo ticks "
                         f"(servo_period={T:g} s)")
    return int(r)


def tick_ages(servo_delay_ticks, sensor_ticks, latency_frames):
    """Ages ``A_i = d + L N + i`` (ticks) of the fixture's commands in a frame.

    Parameters
    ----------
    servo_delay_ticks, sensor_ticks, latency_frames : int
        ``d``, ``N`` and ``L`` (>= 0, ``N`` >= 1).

    Returns
    -------
    ndarray of int, shape (N,)
        Ticks from the camera sample to the start of the tick in which the
        command formed at tick ``i`` of the frame is applied.

    Examples
    --------
    >>> tick_ages(1, 10, 1).tolist()
    [11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
    """
    d, N, L = int(servo_delay_ticks), int(sensor_ticks), int(latency_frames)
    if d < 0 or N < 1 or L < 0:
        raise ValueError(f"servo_delay_ticks={d}, sensor_ticks={N}, latency_frames={L}: "
                         "need d >= 0, N >= 1, L >= 0")
    return d + L * N + np.arange(N)


def _law_coefficients(eps, ct, derivatives=True):
    """``(a_t, a_r)`` of :func:`_rates` (``n = a_t sin(delta) + a_r
    cos(delta)``) and, with ``derivatives``, their derivatives in ``eps``:
    the one place these operations are written, so :func:`_rates`,
    :func:`_rate_n` and :func:`_rate_n_dn` give the same numbers."""
    q = 1.0 + eps * eps
    at = (1.0 + ct * eps * eps) / q
    ar = -(1.0 - ct) * eps / q
    if not derivatives:
        return at, ar
    dat = 2.0 * eps * (ct - 1.0) / (q * q)
    dar = -(1.0 - ct) * (1.0 - eps * eps) / (q * q)
    return at, ar, dat, dar


def _rates(eps, delta, ct):
    """``(e'/V, sigma'/V)`` of the law on the circle and their derivatives.

    Returns ``n, dn/deps, dn/ddelta, w = d(sigma'/V)/deps`` (``sigma'/V`` at
    ``kappa e = 0``; the ``1/(1 + kappa e)`` factor is the separate term
    ``-kappa e`` of the linearisation).
    """
    at, ar, dat, dar = _law_coefficients(eps, ct)
    s, c = np.sin(delta), np.cos(delta)
    n = at * s + ar * c
    dn_de = dat * s + dar * c
    dn_dd = at * c - ar * s
    w = dat * c - dar * s
    return n, dn_de, dn_dd, w


def _law_true_push(eps, delta, ct):
    """``(e'/V, sigma'/V)`` when the push is along the *current* tangent.

    The canonical operator of the simulator (``HumanModel.canonical()``)
    pushes along the true tangent at the tool, which has turned by
    ``delta`` from the held ``D``: eqs. (8), (11) written out in the held
    sample's frame ``(t_m, n_m)`` (``n_m`` away from the centre; the true
    tangent ``cos(delta) t_m - sin(delta) n_m``).
    """
    c, s_ = np.cos(delta), np.sin(delta)
    fx, fy = c, -s_                       # the push, in units of F
    dx, dy = fx, -eps * np.ones_like(delta)   # D_g / ((1 - k_d) F): [D] f - eps n_m
    nrm = np.hypot(dx, dy)
    wx, wy = dx / nrm, dy / nrm
    wf = wx * fx + wy * fy
    vx = wf * wx + ct * (fx - wf * wx)    # v / (c F)
    vy = wf * wy + ct * (fy - wf * wy)
    return s_ * vx + c * vy, c * vx - s_ * vy


def _rates_true_push(eps, delta, ct, h=1e-6):
    """As :func:`_rates` for the push along the current tangent (central
    differences of :func:`_law_true_push`; the law is smooth, h = 1e-6)."""
    n, _ = _law_true_push(eps, delta, ct)
    n_p, s_p = _law_true_push(eps + h, delta, ct)
    n_m, s_m = _law_true_push(eps - h, delta, ct)
    n_dp, _ = _law_true_push(eps, delta + h, ct)
    n_dm, _ = _law_true_push(eps, delta - h, ct)
    return n, (n_p - n_m) / (2 * h), (n_dp - n_dm) / (2 * h), (s_p - s_m) / (2 * h)


def _rate_n(eps, delta, ct):
    """``n`` of :func:`_rates` alone (the same operations, so the same
    numbers): the steady offset's root search needs no derivatives."""
    at, ar = _law_coefficients(eps, ct, derivatives=False)
    s, c = np.sin(delta), np.cos(delta)
    return at * s + ar * c


def _rate_n_true_push(eps, delta, ct):
    """``n`` of :func:`_rates_true_push` alone (its first law evaluation)."""
    return _law_true_push(eps, delta, ct)[0]


#: The ``n``-only form of each rates function (:func:`_steady_eps`).
_RATE_N = {_rates: _rate_n, _rates_true_push: _rate_n_true_push}


def _rate_n_dn(eps, delta, ct):
    """``(n, dn/deps)`` of :func:`_rates` alone (the same operations)."""
    at, ar, dat, dar = _law_coefficients(eps, ct)
    s, c = np.sin(delta), np.cos(delta)
    return at * s + ar * c, dat * s + dar * c


def _rate_n_dn_true_push(eps, delta, ct, h=1e-6):
    """``(n, dn/deps)`` of :func:`_rates_true_push` alone (three of its
    five law evaluations, the same operations)."""
    n, _ = _law_true_push(eps, delta, ct)
    n_p, _s_p = _law_true_push(eps + h, delta, ct)
    n_m, _s_m = _law_true_push(eps - h, delta, ct)
    return n, (n_p - n_m) / (2 * h)


#: The ``(n, dn/deps)`` form of each rates function (the offset's Newton
#: iteration of :mod:`analysis.floquet`).
_RATE_N_DN = {_rates: _rate_n_dn, _rates_true_push: _rate_n_dn_true_push}


def _tick_mean(fun, alpha, ages):
    """Mean of ``fun(delta)`` over each application tick, ``delta = alpha (A + u)``."""
    u = 0.5 * (_GAUSS[0] + 1.0)
    wts = 0.5 * _GAUSS[1]
    delta = alpha * (ages[:, None] + u[None, :])
    return [np.sum(wts * f, axis=-1) for f in fun(delta)]


def _steady_eps(alpha, ages, ct, h_over_a, rates=None):
    """Forced offset ``epsilon_0``: the frame-mean error rate vanishes.

    ``h_over_a`` adds the operator's correction ``-h e = -(h/a) V (1-c_tau)
    epsilon`` (his force along the current normal).
    """
    from scipy.optimize import brentq

    rates = _rates if rates is None else rates
    rate_n = _RATE_N.get(rates)
    if rate_n is None:
        def rate_n(eps, dl, ct):
            return rates(eps, dl, ct)[0]

    def mean_rate(eps):
        n = _tick_mean(lambda dl: (rate_n(eps, dl, ct),), alpha, ages)[0]
        return float(np.mean(n)) - h_over_a * (1.0 - ct) * eps

    if alpha == 0.0:
        return 0.0
    if not (alpha * (ages[-1] + 1) < 0.5 * math.pi and mean_rate(1.0) < 0.0):
        raise ValueError(
            f"curvature x speed x T = {alpha:g} rad per tick: the fixture cannot hold "
            "the bend (the normal turns by pi/2 or more within the loop delay, or the "
            "law's correction, at most at epsilon = 1, is below the outward drift of "
            "the held tangent); no steady offset, no frozen model")
    return brentq(mean_rate, 0.0, 1.0, xtol=1e-15, rtol=1e-13)


@dataclass(frozen=True)
class FrozenCurvatureBoundary:
    """Stability boundary of the path loop frozen at one curvature.

    Attributes
    ----------
    curvature : float
        ``kappa`` (1/m).
    kd_star, g_star : float
        Upper end of the stable piece containing ``k_d = 0+`` and
        ``g* = k_d*/(1 - k_d*)``; ``nan`` when no transition lies in
        ``(0, 1)``.
    g_star_straight : float
        The same at ``kappa = 0`` (the canonical model).
    log_shift : float
        ``ln(g* / g*_straight)``: positive when the bend tolerates more
        gain.
    mean_turn_rad : float
        Mean turn ``Delta`` of the normal from the sample to the middle of
        the application tick, ``kappa V T (d + L N + (N - 1)/2 + 1/2)`` (rad).
    steady_epsilon : float
        Forced offset ``epsilon_0 = g s e_0`` (dimensionless; ``e_0`` in m
        is ``epsilon_0 / (g s)``).
    input_factor : ndarray, shape (N,)
        Per-tick factor of the fixture's correction against the straight
        path's (``-(d e'/d epsilon) / (V (1 - c_tau))`` at the offset).
    turn_feedback_per_s : float
        ``V^2 kappa^2 (mean age) T`` (1/s): the size of effect 2 above, for
        comparison with the critical loop gain.
    method : str
        How the boundary was found.
    """

    curvature: float
    kd_star: float
    g_star: float
    g_star_straight: float
    log_shift: float
    mean_turn_rad: float
    steady_epsilon: float
    input_factor: np.ndarray
    turn_feedback_per_s: float
    method: str


def _parse(user, design):
    unknown = sorted(set(design) - set(_KEYS) - {"k_d"})
    if unknown:
        raise TypeError(f"unknown keyword(s) {unknown}; allowed: {sorted(_KEYS)}")
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")
    p = {k: float(design[k]) for k in _KEYS if k in design}
    for k in ("c", "force", "servo_period", "error_scale"):
        if not (k in p and p[k] > 0 and math.isfinite(p[k])):
            raise ValueError(f"{k}={design.get(k)!r} must be given and > 0")
    ct = p.get("c_tau", 0.0)
    if not 0.0 <= ct < 1.0:
        raise ValueError(f"c_tau={ct:g} is outside [0, 1) (c_tau = 1 has no fixture loop)")
    T = p["servo_period"]
    N = _ticks(p.get("sensor_period", T), T, "sensor_period")
    if N < 1:
        raise ValueError(f"sensor_period={p.get('sensor_period'):g} s must be >= servo_period")
    d = _ticks(p.get("servo_delay", 0.0), T, "servo_delay")
    L = _ticks(p.get("sensor_latency", 0.0), N * T, "sensor_latency")
    Kh = p.get("human_gain", 0.0) if user == "human" else 0.0
    dh = _ticks(p.get("human_delay", 0.0), T, "human_delay") if user == "human" else 0
    if user == "perfect" and (p.get("human_gain", 0.0) or p.get("human_delay", 0.0)):
        raise ValueError("human_gain and human_delay must be 0 with user='perfect'")
    return p, ct, T, N, d, L, Kh, dh


class _Model:
    """Tick maps of the perturbation on the error history (one curvature)."""

    def __init__(self, curvature, p, ct, T, N, d, L, Kh, dh, terms=_TERMS, true_push=False):
        self.N, self.d, self.L, self.dh, self.T = N, d, L, dh, T
        self.ct = ct
        self.V = p["c"] * p["force"]
        self.s = p["error_scale"]
        self.h = p["c"] * ct * Kh
        self.kappa = float(curvature)
        self.terms = frozenset(terms)
        self.ages = tick_ages(d, N, L)
        self.alpha = self.kappa * self.V * T
        # history e[k] .. e[k-H+1]: a turn reaches back to the sample of the oldest
        # command inside the age (two ages) and the operator to d + d_h
        self.H = max(2 * int(self.ages[-1]) + 1, d + dh) + 1
        # the perfect user pushes along the held D; the canonical operator
        # along the true tangent
        self.rates = _rates_true_push if true_push else _rates
        # the frame map's index pattern: per tick k, the command's frame
        # position i, its age A and the (j, ij, j + A_ij) of the turn terms
        ages = [int(a) for a in self.ages]
        self._ticks = []
        for k in range(N):
            i = (k - d) % N
            A = ages[i]
            terms_k = [(j, (k - j - d) % N, j + ages[(k - j - d) % N]) for j in range(A + 1)]
            self._ticks.append((i, A, terms_k))
        self._shift = np.zeros((self.H, self.H))
        self._shift[1:, :-1] = np.eye(self.H - 1)

    def factors(self, g):
        """Per-tick coefficients at the offset for the gain ``g``."""
        if self.h == 0.0 and getattr(self, "_cache", None) is not None:
            return self._cache  # without the operator the offset is free of g
        a_unit = self.V * (1.0 - self.ct) * self.s  # a per unit g (1/s)
        h_over_a = self.h / (a_unit * g)
        eps0 = _steady_eps(self.alpha, self.ages, self.ct, h_over_a, self.rates)
        dn_de, dn_dd, w = _tick_mean(
            lambda dl: self.rates(eps0, dl, self.ct)[1:], self.alpha, self.ages)
        if self.h == 0.0:
            self._cache = (eps0, dn_de, dn_dd, w)
        return eps0, dn_de, dn_dd, w

    def frame_map(self, g):
        """Monodromy matrix of one frame at the gain ``g`` (state: e history)."""
        N, d, T, V, H = self.N, self.d, self.T, self.V, self.H
        gs = g * self.s
        eps0, dn_de, dn_dd, w = self.factors(g)
        if "offset" not in self.terms:   # the straight path's correction
            dn_de = np.full(N, -(1.0 - self.ct))
        kt = self.kappa if "turn" in self.terms else 0.0
        kw = self.kappa if "speed" in self.terms else 0.0
        # the row's terms as Python floats, each product in the order of
        # ``T * V * dn_dd[i] * kt * T * wt * (-V * kt)`` (the same IEEE
        # operations as on numpy scalars; ``x * wt`` is ``x`` for wt = 1)
        de, dd, wl = np.asarray(dn_de).tolist(), np.asarray(dn_dd).tolist(), w.tolist()
        TV, nVk = T * V, -V * kt
        Phi = np.eye(H)
        for k in range(N):  # tick k of the frame (sample at k = 0)
            # d(e[k+1] - e[k]) / d(history), history[j] = e[k-j]; i the frame
            # position of the command applied now, A its age
            i, A, terms_k = self._ticks[k]
            row = [0.0] * H
            # 1. the fixture's correction from the held sample e[k - A]
            row[A] += TV * de[i] * gs
            # 2.-3. the turn since the sample: kappa * sum of the closest point's
            # speed perturbations over ticks k-A .. k-1, plus half of tick k
            # (weight 1/2 at j = 0); the closest point's speed at tick k-j:
            # -V kappa e + V w gs e_sample
            p1 = TV * dd[i] * kt * T
            p2 = TV * dd[i] * kw * T
            for j, ij, jA in terms_k:
                if j == 0:
                    row[j] += p1 * 0.5 * nVk
                    row[jA] += p2 * 0.5 * V * wl[ij] * gs
                else:
                    row[j] += p1 * nVk
                    row[jA] += p2 * V * wl[ij] * gs
            # the operator: -h e[k - d - d_h] along the current normal
            if self.h:
                row[d + self.dh] -= T * self.h
            M = self._shift.copy()
            M[0] = row
            M[0, 0] += 1.0
            Phi = M @ Phi
        return Phi, eps0, dn_de

    def log_rho(self, g):
        """``ln`` of the frame map's spectral radius (per frame)."""
        Phi = self.frame_map(g)[0]
        return float(np.log(np.max(np.abs(np.linalg.eigvals(Phi)))))


def _first_crossing(fun, g_lo, g_hi, n=40):
    """Smallest ``g`` in ``[g_lo, g_hi]`` with ``fun(g) = 0`` (``fun < 0`` below)."""
    from scipy.optimize import brentq

    grid = np.geomspace(g_lo, g_hi, n)
    prev = fun(grid[0])
    if prev >= 0.0:
        raise ValueError(f"not stable at g={grid[0]:g}: no stable piece from 0+ to bracket")
    for g in grid[1:]:
        cur = fun(g)
        if cur >= 0.0:
            return math.exp(brentq(lambda x: fun(math.exp(x)),
                                   math.log(grid[grid < g][-1]), math.log(g), xtol=1e-12))
        prev = cur
    return math.nan


def _g_straight(user, design):
    from analysis.stability import stable_kd_intervals

    kw = {k: design[k] for k in _KEYS if k in design}
    if user == "perfect":
        kw.pop("human_gain", None)
        kw.pop("human_delay", None)
    s = stable_kd_intervals("path", user, **kw)
    kd = s.intervals[0][1]
    return kd / (1.0 - kd)


def frozen_curvature_boundary(curvature, user="perfect", *, terms=_TERMS, **design):
    """Stable ``k_d`` limit of the path loop frozen at a curvature.

    Parameters
    ----------
    curvature : float
        Path curvature ``kappa >= 0`` (1/m); the sine's crests have
        ``A k^2`` = 282 /m (radius 3.55 mm).
    user : {"perfect", "human"}
        The perfect user or the canonical operator (see the module notes).
    terms : tuple of str, optional
        Which of the effects ``"offset"`` (1), ``"turn"`` (2) and
        ``"speed"`` (3) of the module notes to keep (default all), to
        attribute the shift.
    **design
        The path keywords of :func:`models.params.paper_design` (``c``,
        ``c_tau``, ``force``, ``servo_period``, ``servo_delay``,
        ``sensor_period``, ``sensor_latency``, ``human_gain``,
        ``human_delay``, ``error_scale``; ``k_d`` is ignored).

    Returns
    -------
    FrozenCurvatureBoundary

    Raises
    ------
    ValueError
        For a negative curvature, a design outside range, or a bend the law
        cannot hold (no steady offset).
    TypeError
        For unknown keywords.
    """
    kappa = float(curvature)
    if not (kappa >= 0.0 and math.isfinite(kappa)):
        raise ValueError(f"curvature={curvature!r} is outside [0, inf) 1/m")
    p, ct, T, N, d, L, Kh, dh = _parse(user, design)
    bad = sorted(set(terms) - set(_TERMS))
    if bad:
        raise ValueError(f"terms={tuple(terms)!r}: unknown {bad}; allowed {_TERMS}")
    g0 = _g_straight(user, {**p})
    m = _Model(kappa, p, ct, T, N, d, L, Kh, dh, terms, true_push=user == "human")
    g = _first_crossing(m.log_rho, g0 / 4.0, g0 * 4.0)
    kd = g / (1.0 + g) if math.isfinite(g) else math.nan
    eps0, dn_de = (m.factors(g)[:2] if math.isfinite(g) else (math.nan, np.full(N, np.nan)))
    mean_age = float(np.mean(m.ages)) + 0.5
    return FrozenCurvatureBoundary(
        curvature=kappa, kd_star=kd, g_star=g, g_star_straight=g0,
        log_shift=math.log(g / g0) if math.isfinite(g) else math.nan,
        mean_turn_rad=m.alpha * mean_age, steady_epsilon=float(eps0),
        input_factor=-np.asarray(dn_de) / (1.0 - ct),
        turn_feedback_per_s=m.V ** 2 * kappa ** 2 * mean_age * T,
        method="tick-level monodromy of the linearisation on a circle; brentq in ln g "
               "on ln rho = 0 (first crossing of a 40-point grid over [g0/4, 4 g0])")


@dataclass(frozen=True)
class SineCurvatureShift:
    """Quasi-static prediction of the sine path's boundary shift.

    Attributes
    ----------
    log_shift : float
        ``ln(g*_sine / g*_straight)`` at which the frame growth rate,
        averaged uniformly in arc length over a half wavelength, vanishes.
    crest : FrozenCurvatureBoundary
        The frozen model at the crest's curvature (the largest shift).
    g_star_straight : float
    n_points : int
        Arc-length points of the average.
    method : str
    """

    log_shift: float
    crest: FrozenCurvatureBoundary
    g_star_straight: float
    n_points: int
    method: str


def sine_curvature_shift(user="perfect", *, path=None, n_points=64, **design):
    """Boundary of the sine path predicted from the frozen-curvature model.

    Parameters
    ----------
    user : {"perfect", "human"}
    path : models.tasks.SinePath, optional
        Default the paper's (35 mm amplitude, 70 mm wavelength).
    n_points : int, optional
        Arc-length points over a half wavelength (midpoint rule), >= 8;
        default 64 (the crest is narrow in arc length: 48 and 96 points
        agree to 1e-5 in ln g on the validation grid's cases).
    **design
        As :func:`frozen_curvature_boundary`.

    Returns
    -------
    SineCurvatureShift
    """
    from models.tasks import SinePath

    if int(n_points) != n_points or n_points < 8:
        raise ValueError(f"n_points={n_points!r} is outside [8, inf) (whole)")
    path = SinePath() if path is None else path
    p, ct, T, N, d, L, Kh, dh = _parse(user, design)
    kw = path.wavenumber
    A = path.amplitude
    # midpoints in arc length over half a wavelength (|curvature| has that period)
    xs = np.linspace(0.0, 0.5 * path.wavelength, 4001)
    ds = np.sqrt(1.0 + (A * kw * np.cos(kw * xs)) ** 2)
    sig = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(xs))])
    targets = (np.arange(n_points) + 0.5) / n_points * sig[-1]
    x = np.interp(targets, sig, xs)
    slope = A * kw * np.cos(kw * x)
    kap = A * kw ** 2 * np.abs(np.sin(kw * x)) / (1.0 + slope ** 2) ** 1.5
    models = [_Model(k, p, ct, T, N, d, L, Kh, dh, true_push=user == "human") for k in kap]
    g0 = _g_straight(user, {**p})

    def mean_log_rho(g):
        return float(np.mean([m.log_rho(g) for m in models]))

    g = _first_crossing(mean_log_rho, g0 / 4.0, g0 * 4.0, n=24)
    crest = frozen_curvature_boundary(A * kw ** 2, user, **design)
    return SineCurvatureShift(
        log_shift=math.log(g / g0) if math.isfinite(g) else math.nan, crest=crest,
        g_star_straight=g0, n_points=int(n_points),
        method="mean over arc length of the frozen frame growth ln rho(g, kappa); "
               "brentq in ln g")


#: How :func:`frozen_curvature_bounds` bounds a curve that is not periodic.
FROZEN_BOUNDS_METHOD = (
    "frozen curvature: the path loop at each sampled arc position is the loop on the "
    "circle of that curvature (frozen_curvature_boundary); the bound is the smallest "
    "frozen boundary over the samples (the curve's parameter grid and, for a "
    "waypoint spline, both sides of every knot: its second derivative is piecewise linear, so "
    "its curvature peaks at or near the knots)")
#: Its assumptions (stated in every result).
FROZEN_BOUNDS_ASSUMPTIONS = (
    "the curvature varies slowly over the loop's memory (the delay and the settling "
    "time): frozen-time reasoning, not a proof for the time-varying loop (every frozen "
    "loop stable does not imply the time-varying loop stable); curvature sampled, "
    "not certified between samples; the first-order linearisation of this module "
    "(second-order terms dropped: 8.6e-4 relative on a 3.55 mm circle, "
    "analysis.orbit_floquet); the perfect user or the canonical operator")


@dataclass(frozen=True)
class FrozenCurvatureBounds:
    """Frozen-curvature bounds of a curve that is not periodic.

    Attributes
    ----------
    kd_bound : float
        Smallest frozen boundary over the samples (the frozen-curvature
        bound on ``k_d``).
    kd_largest : float
        Largest frozen boundary over the samples.
    curvature_at_bound : float
        ``|kappa|`` (1/m) of the sample that sets ``kd_bound``.
    curvature_range : (float, float)
        Smallest and largest ``|kappa|`` sampled (1/m).
    samples : int
        Arc positions sampled.
    kd_straight : float
        The straight path's boundary (``kappa = 0``).
    method, assumptions : str
    """

    kd_bound: float
    kd_largest: float
    curvature_at_bound: float
    curvature_range: tuple
    samples: int
    kd_straight: float
    method: str = FROZEN_BOUNDS_METHOD
    assumptions: str = FROZEN_BOUNDS_ASSUMPTIONS


def curve_curvature(curve, samples=201):
    """Parameters and signed curvature of a planar curve fixture.

    Parameters
    ----------
    curve : models.fixtures.Curve (or any planar one-parameter fixture)
    samples : int
        Grid points over the parameter's bounds (the knots of a
        :meth:`~models.fixtures.Curve.from_waypoints` spline are added).

    Returns
    -------
    s, kappa : ndarray
        ``kappa = (x' y'' - y' x'') / |r'|^3`` (1/m).
    """
    import sympy as sp

    ref = getattr(curve, "reference", None)
    params = getattr(curve, "params", ())
    if ref is None or len(params) != 1 or ref.shape[0] != 2 or curve.bounds is None:
        raise ValueError(f"curve={curve!r} must be a planar one-parameter fixture with "
                         "bounds (models.fixtures.Curve)")
    if int(samples) != samples or samples < 3:
        raise ValueError(f"samples={samples!r} is outside [3, inf) (whole)")
    (s,) = params
    x, y = ref[0], ref[1]
    xs, ys = sp.diff(x, s), sp.diff(y, s)
    xss, yss = sp.diff(xs, s), sp.diff(ys, s)
    f = sp.lambdify(s, [xs, ys, xss, yss], "numpy")
    lo, hi = curve.bounds
    grid = np.linspace(lo, hi, int(samples))
    wp = getattr(curve, "waypoints", None)
    if wp is not None:
        knots = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
        eps = 1e-12 * max(1.0, hi - lo)
        # both sides of each interior knot (the Piecewise switches there)
        grid = np.concatenate([grid, knots, np.clip(knots - eps, lo, hi)])
    grid = np.unique(np.clip(grid, lo, hi))
    vals = [np.broadcast_to(np.asarray(v, float), grid.shape) for v in f(grid)]
    a, b, c, d = vals
    kappa = (a * d - b * c) / np.hypot(a, b) ** 3
    return grid, kappa


def frozen_curvature_bounds(curve, user="perfect", *, samples=201, max_boundaries=33,
                            **design):
    """Frozen-curvature bounds on ``k_d`` along a curve that is not periodic.

    Parameters
    ----------
    curve : models.fixtures.Curve
        E.g. :meth:`~models.fixtures.Curve.from_waypoints`.
    user : {"perfect", "human"}
    samples : int
        Parameter grid for the curvature (:func:`curve_curvature`).
    max_boundaries : int
        Frozen boundaries evaluated: the sampled ``|kappa|`` values are
        thinned to at most this many, keeping the smallest and the largest
        (the frozen boundary is a smooth function of ``|kappa|``).
    **design
        The path keywords of :func:`models.params.paper_design`.

    Returns
    -------
    FrozenCurvatureBounds

    Raises
    ------
    ValueError
        For a curve the law cannot hold at some sampled curvature (no steady
        offset: the bound does not exist), or bad arguments.
    """
    if int(max_boundaries) != max_boundaries or max_boundaries < 2:
        raise ValueError(f"max_boundaries={max_boundaries!r} is outside [2, inf) (whole)")
    _s, kappa = curve_curvature(curve, samples)
    ak = np.unique(np.abs(kappa))
    if ak.size > max_boundaries:
        keep = np.unique(np.round(np.linspace(0, ak.size - 1, int(max_boundaries))).astype(int))
        ak = ak[keep]
    kds = np.array([frozen_curvature_boundary(float(k), user, **design).kd_star for k in ak])
    if not np.all(np.isfinite(kds)):
        bad = ak[~np.isfinite(kds)]
        raise ValueError(f"no frozen boundary in (0, 1) at |kappa| = {bad[0]:.6g} 1/m")
    i = int(np.argmin(kds))
    k0 = frozen_curvature_boundary(0.0, user, **design).kd_star
    return FrozenCurvatureBounds(kd_bound=float(kds[i]), kd_largest=float(np.max(kds)),
                                 curvature_at_bound=float(ak[i]),
                                 curvature_range=(float(ak[0]), float(ak[-1])),
                                 samples=int(_s.size), kd_straight=float(k0))
