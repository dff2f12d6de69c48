"""The paper's observations (section IV.B), explained by the linear analysis.

Why the autonomous cone tolerates a much larger ``k_d`` than the cooperative
path (:func:`explain_kd_gap`: each keyword, group of keywords and the user
replaced in turn), and the margins, spectral radius and time constant of the
paper's choices (:func:`design_figures`, :data:`PAPER_CHOICES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.params import paper_design

from .._common import _g_from_kd
from .cases import _CASE_KEYWORDS
from .plan import _first_upper, loop_delay

__all__ = ["FactorStep", "KdGapExplanation", "explain_kd_gap", "DesignFigures",
           "design_figures", "PAPER_CHOICES"]


@dataclass(frozen=True)
class FactorStep:
    """The linear boundary with some keywords replaced.

    Attributes
    ----------
    name : str
        What was replaced (``"error_scale"``, ``"timing"``, ...).
    replaced : dict
        The keywords and values put in (``user`` included when it changes).
    kd_star, g_star : float
        Upper end of the stable piece containing 0+ and its
        ``g = k_d / (1 - k_d)`` (nan if none below 1).
    log_ratio : float
        ``ln(g* / g*_base)``: the step's share of the total
        ``ln(g*_target / g*_base)``.
    a_star : float
        Critical fixture loop gain ``c (1 - c_tau) F s g*`` (1/s).
    """

    name: str
    replaced: dict
    kd_star: float
    g_star: float
    log_ratio: float
    a_star: float


@dataclass(frozen=True)
class KdGapExplanation:
    """Why one task/user tolerates a much larger ``k_d`` than another.

    The loop gain is ``a = c (1 - c_tau) F s g`` (eq. 11 linearised,
    ``g = k_d / (1 - k_d)``): the stable limit ``g*`` is the critical
    loop gain ``a*`` (set by the timing: sample rate and delays, and the
    operator's loop) divided by the product ``c (1 - c_tau) F s``.

    Attributes
    ----------
    base, target : (str, str)
        ``(task, user)`` of the two designs (default the cooperative path
        and the autonomous cone).
    base_design, target_design : dict
        Their keywords (``k_d`` excluded).
    base_step, target_step : FactorStep
        The two boundaries.
    one_at_a_time : tuple of FactorStep
        Each keyword (and the user) of ``base`` replaced by ``target``'s,
        one at a time, the others kept.
    grouped : tuple of FactorStep
        Dimensionally consistent groups, one at a time: ``"timing"`` (servo
        period and delay, sensor period and latency), ``"speed c F s"``
        (the reference speed in error units per second), ``"1 - c_tau"``,
        ``"user"``.
    chain : tuple of FactorStep
        The groups applied cumulatively; the last equals ``target_step``.
    chain_residual : float
        ``|k*_chain_end - k*_target|`` (0 up to the 1e-9 tolerance: the two
        tasks share the canonical linear model).
    tau : (float, float)
        :func:`loop_delay` of base and target (s).
    a_star_approx : (float, float)
        ``pi / (2 tau)`` (1/s), the continuous-time estimate of ``a*``
        (perfect user).
    speed : (float, float)
        ``c F s`` of base and target (error units per second).
    """

    base: tuple
    target: tuple
    base_design: dict
    target_design: dict
    base_step: FactorStep
    target_step: FactorStep
    one_at_a_time: tuple
    grouped: tuple
    chain: tuple
    chain_residual: float
    tau: tuple
    a_star_approx: tuple
    speed: tuple

    @property
    def total_log_ratio(self):
        """``ln(g*_target / g*_base)``."""
        return self.target_step.log_ratio


_TIMING = ("servo_period", "servo_delay", "sensor_period", "sensor_latency")

_HUMAN = ("human_gain", "human_delay")


def _kd_star(task, user, design):
    import warnings

    from ..stability import StabilityWarning, stable_kd_intervals

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        pieces = stable_kd_intervals(task, user, **design).intervals
    return _first_upper(tuple(pieces))


def _step(name, replaced, task, user, design, g_base):
    kd = _kd_star(task, user, design)
    g = float(_g_from_kd(kd)) if math.isfinite(kd) else math.nan
    per_g = design["c"] * (1.0 - design["c_tau"]) * design["force"] * design["error_scale"]
    return FactorStep(name=name, replaced=dict(replaced), kd_star=kd, g_star=g,
                      log_ratio=math.log(g / g_base) if g_base else 0.0,
                      a_star=per_g * g)


def _with(task, user, design, repl):
    """``(task, user, design)`` with ``repl`` put in.

    Switching to the perfect user drops the operator's keywords.  While the
    operator stays, replacing ``c`` keeps the operator's own loop gain
    ``h = c c_tau K_h`` (``K_h`` rescaled, recorded): ``c`` is then a factor
    of the fixture loop only (``c_tau`` is not rescaled: ``c_tau = 0``
    blocks the operator's corrective force, which is physics).
    """
    d = dict(design)
    repl = dict(repl)
    user2 = repl.get("user", user)
    if user2 == "human" and "c" in repl and "human_gain" not in repl:
        repl["human_gain"] = d["human_gain"] * d["c"] / repl["c"]
    d.update({k: v for k, v in repl.items() if k != "user"})
    if user2 == "perfect":
        d["human_gain"], d["human_delay"] = 0.0, 0.0
    return task, user2, d, repl


def _step_with(name, task, user, design, repl, g_base):
    t, u, d, r = _with(task, user, design, repl)
    return _step(name, r, t, u, d, g_base)


def explain_kd_gap(base=("path", "human"), target=("rcm", "perfect")):
    """Attribute the gap between two stable ``k_d`` limits to its factors.

    Every keyword of ``base`` that differs from ``target`` is replaced by
    the target's value, one at a time (the others kept at the base's), and
    the exact linear boundary recomputed (:func:`stable_kd_intervals`);
    then the same for the dimensionally consistent groups, and cumulatively
    (user first).  For the perfect user ``g* = a*(timing) / (c (1 - c_tau)
    F s)`` exactly, so the log ratios of the gain factors add; the timing
    keywords and the operator change the critical loop gain ``a*``.  While
    the operator stays in the loop, replacing ``c`` keeps the operator's
    loop gain ``h = c c_tau K_h`` (``K_h`` rescaled and recorded).

    Parameters
    ----------
    base, target : (str, str)
        ``(task, user)``; the designs are :func:`models.params.paper_design`.
        The target's user must be ``"perfect"`` or equal to the base's.

    Returns
    -------
    KdGapExplanation

    Raises
    ------
    ValueError
        For a human target with a perfect base.

    Examples
    --------
    >>> x = explain_kd_gap(("path", "perfect"), ("rcm", "perfect"))
    >>> round(x.base_step.kd_star, 4), round(x.target_step.kd_star, 4)
    (0.1917, 0.9967)
    >>> [(s.name, round(s.log_ratio, 2)) for s in x.grouped]
    [('timing', 2.31), ('speed c F s', 5.19), ('1 - c_tau', -0.36)]
    """
    (bt, bu), (tt, tu) = base, target
    if tu == "human" and bu != "human":
        raise ValueError(f"target={target!r}: a human target needs a human base")
    bd = paper_design(bt, bu)
    td = paper_design(tt, tu)
    bd.pop("k_d")
    td.pop("k_d")
    b0 = _step("base", {}, bt, bu, bd, 0.0)
    g0 = b0.g_star
    tstep = _step("target", {}, tt, tu, td, g0)
    task = bt  # the canonical linear model is the same for both tasks
    one = []
    if bu != tu:
        one.append(_step_with("user", task, bu, bd, {"user": tu}, g0))
    for k in _CASE_KEYWORDS:
        if bd[k] == td[k]:
            continue
        repl = {k: td[k]}
        if k == "sensor_period":
            # keep the latency in seconds (a whole number of the new frames)
            lat = bd["sensor_latency"] / td[k]
            if abs(lat - round(lat)) > 1e-9 * max(1.0, lat):
                raise ValueError(f"sensor_latency={bd['sensor_latency']:g} s is not a "
                                 f"whole number of frames of {td[k]:g} s")
        one.append(_step_with(k, task, bu, bd, repl, g0))
    groups = []
    if bu != tu:
        groups.append(("user", {"user": tu}))
    groups += [("timing", {k: td[k] for k in _TIMING}),
               ("speed c F s", {k: td[k] for k in ("c", "force", "error_scale")}),
               ("1 - c_tau", {"c_tau": td["c_tau"]})]
    grouped = [_step_with(n, task, bu, bd, r, g0) for n, r in groups]
    chain, acc = [], {}
    for n, r in groups:
        acc.update(r)
        chain.append(_step_with(n, task, bu, bd, acc, g0))
    resid = abs(chain[-1].kd_star - tstep.kd_star)
    taus = (loop_delay(bd), loop_delay(td))
    return KdGapExplanation(
        base=tuple(base), target=tuple(target), base_design=bd, target_design=td,
        base_step=b0, target_step=tstep, one_at_a_time=tuple(one),
        grouped=tuple(grouped), chain=tuple(chain), chain_residual=resid,
        tau=taus, a_star_approx=tuple(math.pi / (2 * t) for t in taus),
        speed=(bd["c"] * bd["force"] * bd["error_scale"],
               td["c"] * td["force"] * td["error_scale"]))


@dataclass(frozen=True)
class DesignFigures:
    """Stability figures of one design (``k_d`` given).

    Attributes
    ----------
    task, user : str
    k_d : float
    a, h : float
        Fixture and operator loop gains (1/s).
    spectral_radius : float
        Of the (lifted) closed loop, per ``dt``.
    time_constant_s : float
        ``-dt / ln rho``: the slowest mode's decay time (s; negative: the
        e-folding time of the growth when unstable).
    dominant_frequency_hz : float
        ``angle(z) / (2 pi dt)`` of the dominant root.
    margins : Margins or None
        :func:`analysis.margins.margins` (stable designs).
    kd_max : float
        Upper end of the stable piece containing 0+.
    dt : float
    """

    task: str
    user: str
    k_d: float
    a: float
    h: float
    spectral_radius: float
    time_constant_s: float
    dominant_frequency_hz: float
    margins: object
    kd_max: float
    dt: float


#: The paper's designs (section IV.B and V.B) and the question what 0.5
#: would do on the path.
PAPER_CHOICES = (("rcm", "perfect", 0.5), ("path", "human", 0.08),
                 ("rcm", "human", 0.08), ("path", "human", 0.5),
                 ("path", "perfect", 0.5))


def design_figures(task, user, k_d, *, with_margins=True):
    """Margins, spectral radius and time constant of one design.

    Parameters
    ----------
    task, user : str
    k_d : float
        In [0, 1); the other keywords are :func:`models.params.paper_design`.
    with_margins : bool
        Compute :func:`analysis.margins.margins` (stable designs only).

    Returns
    -------
    DesignFigures

    Examples
    --------
    >>> f = design_figures("path", "human", 0.5, with_margins=False)
    >>> round(f.spectral_radius, 4), round(f.time_constant_s * 1e3, 1)
    (1.9684, -49.2)
    """
    import symbolic

    d = paper_design(task, user, k_d=k_d)
    pa = symbolic.plant_arrays(task, user, **d)
    lam = np.linalg.eigvals(pa.A)
    i = int(np.argmax(np.abs(lam)))
    rho = float(abs(lam[i]))
    a, h = symbolic.loop_gains(task, user, c=d["c"], c_tau=d["c_tau"], k_d=k_d,
                               force=d["force"], human_gain=d["human_gain"],
                               error_scale=d["error_scale"])
    m = None
    if with_margins and rho < 1.0:
        from ..margins import margins

        m = margins(task, user, **d)
    design = dict(d)
    design.pop("k_d")
    return DesignFigures(task=task, user=user, k_d=float(k_d), a=float(a), h=float(h),
                         spectral_radius=rho,
                         time_constant_s=-pa.dt / math.log(rho) if rho != 1 else math.inf,
                         dominant_frequency_hz=abs(float(np.angle(lam[i]))) / (2 * math.pi * pa.dt),
                         margins=m, kd_max=_kd_star(task, user, design), dt=pa.dt)
