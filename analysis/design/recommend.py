r"""Margin-limited fastest ``k_d``: :func:`recommend_kd`.

The design rule and its closed forms are described in :mod:`analysis.design`.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field

import numpy as np

from .._memo import in_design_scope, shared
from .loop import _closed, _design_keywords, _rho, _settle_radius, _t99, _unit_gain


#: Largest ``n_forces`` of :func:`recommend_kd`: every grid force costs one exact stable set and one
#: margin computation (0.1-3 s on one core for the paper's designs), so 200
#: forces are at most about 10 minutes; the loop gain is linear in the
#: force, and 200 points resolve a force range to 0.5 % of its width.
#: ``n_forces=10**6`` (days of work) is refused.
MAX_FORCES = 200


#: Relative tolerance of the requirement comparisons (the accuracy of the
#: exact stable-set boundaries, 1e-9).
_REQ_RTOL = 1e-9


#: Relative tolerance on ``g`` of the phase / delay margin limits (brentq).
_G_RTOL = 1e-8


#: Number of forces on which the spectral radius is evaluated.
_RHO_FORCES = 33


#: Number of ``g`` grid points of the spectral-radius search per piece.
_G_GRID = 160


@dataclass(frozen=True)
class KdDesign:
    """Result of :func:`recommend_kd`.

    Attributes
    ----------
    task, user : str
        The model.
    k_d : float or None
        Recommended gain (None when infeasible).
    feasible : bool
        True when every requirement holds at every grid force.
    reason : str
        Why the design is what it is (or why none exists).
    binding : str or None
        The active limit: ``"gain margin"``, ``"lower gain margin"``,
        ``"phase margin"``, ``"delay margin"``, or ``"convergence"`` (the
        unconstrained minimum of the worst-case settling time, below).
    force_range : (float, float)
        ``(F_min, F_max)`` (N, or N m for the cone).
    forces : tuple of float
        Grid on which the margins were checked (ends included).
    requirements : dict
        ``min_gain_margin``, ``min_phase_margin_deg``,
        ``min_delay_margin_s``.
    spectral_radius : float
        Worst-case (largest) spectral radius over the force range, every
        closed-loop root included (also those ``k_d`` does not move).
    worst_rho_force : float
        Force where it occurs.
    convergence_time_s : float
        ``dt ln(100) / (-ln rho)`` of that radius: time to 1/100 of the
        slowest root's mode at the worst force (s).
    dt : float
        Sample time of the (lifted) loop (s).
    gain_margin, phase_margin_deg, delay_margin_s : float
        Smallest value over the grid forces.
    lower_gain_margin : float or None
        Largest lower gain margin over the forces (None if none exists).
    worst_force : dict
        Force of the worst value of each margin (``"gain_margin"``, ...).
    margins : tuple of analysis.margins.Margins
        The margins at each grid force.
    worst_case_at_max_force : bool
        True when the smallest gain, phase and delay margins are all at
        ``F_max`` (the argument of the module docstring, verified).
    settling_time_s : float
        The design objective at the design: the worst over the force range
        of the time (s) in which the fixture's error settles to 1 % after a
        step of its reference offset (the modal envelope of the step
        transient, each root weighted by its residue, :func:`_settle_radius`):
        roots that the fixture loop does not excite or see (a factor ``k_d``
        does not move) do not count, unlike in ``convergence_time_s``.
    objective : str
        What ``k_d`` minimises (the objective's statement).
    proved : bool
        True when the design's verdicts are proved: :attr:`feasible`, every
        gain-margin stable set behind it certified
        (:attr:`analysis.stability.StableSet.certified`), and every grid
        force's margins proved (:attr:`analysis.margins.Margins.proved`).
        The requirements are checked at the grid :attr:`forces` only (between
        them by :attr:`worst_case_at_max_force`'s argument, not proved).
    proof : str
        Why :attr:`proved` is what it is.
    """

    task: str
    user: str
    k_d: float | None
    feasible: bool
    reason: str
    binding: str | None
    force_range: tuple
    forces: tuple
    requirements: dict
    spectral_radius: float
    worst_rho_force: float
    convergence_time_s: float
    dt: float
    gain_margin: float
    phase_margin_deg: float
    delay_margin_s: float
    lower_gain_margin: float | None
    worst_force: dict = field(default_factory=dict)
    margins: tuple = field(default=(), repr=False)
    worst_case_at_max_force: bool = False
    settling_time_s: float = math.nan
    objective: str = ""
    proved: bool = False
    proof: str = ""


#: The fastest-convergence objective of :func:`recommend_kd`, as stated in
#: its results.
OBJECTIVE = ("fastest settling of the fixture's error: the worst over the forces (and "
             "the sampled operators of a box) of the 1 % settling time of the measured "
             "error's step response to the fixture's reference offset (modal envelope, "
             "each closed-loop root weighted by its residue), so roots the fixture loop "
             "neither excites nor sees (factors k_d does not move) do not count")


def _meets(m, req):
    """Which requirements margins ``m`` fails (list of names)."""
    gm, pm, dm = req["min_gain_margin"], req["min_phase_margin_deg"], \
        req["min_delay_margin_s"]
    fails = []
    if not m.stable:
        return ["stability"]
    if m.gain_margin is None or m.gain_margin < gm * (1 - _REQ_RTOL):
        fails.append("gain margin")
    if m.lower_gain_margin is not None and \
            m.lower_gain_margin > (1.0 / gm) * (1 + _REQ_RTOL):
        fails.append("lower gain margin")
    if pm is not None and (m.phase_margin_deg is None or
                           m.phase_margin_deg < pm * (1 - _REQ_RTOL)):
        fails.append("phase margin")
    if dm is not None and (m.delay_margin_s is None or
                           m.delay_margin_s < dm * (1 - _REQ_RTOL)):
        fails.append("delay margin")
    return fails


def _slack(m, req):
    """Smallest relative slack of the requirements (< 0: one fails).

    The gain margin gets the tolerance ``_REQ_RTOL`` (a design on the exact
    gain-margin limit reads back to rounding); phase and delay margins none,
    so the located limits meet them strictly.
    """
    if not m.stable:
        return -1.0
    gm, pm, dm = req["min_gain_margin"], req["min_phase_margin_deg"], \
        req["min_delay_margin_s"]
    out = [(m.gain_margin - gm) / gm + _REQ_RTOL]
    if m.lower_gain_margin is not None:
        out.append((1.0 / gm - m.lower_gain_margin) * gm + _REQ_RTOL)
    if pm is not None:
        out.append((m.phase_margin_deg - pm) / max(pm, 1.0))
    if dm is not None:
        out.append((m.delay_margin_s - dm) / max(dm, 1e-300))
    return float(min(out))


def _bracket_limit(slack, g_ok, g_bad):
    """Largest ``g`` with ``slack >= 0`` between ``g_ok`` (met) and ``g_bad``.

    :func:`scipy.optimize.brentq` on ``log g`` (absolute tolerance
    ``_G_RTOL`` on ``log g``, i.e. relative on ``g``); the root is then
    stepped down by multiples of the tolerance until the requirement is met,
    so the returned ``g`` is on the met side, within about ``2 _G_RTOL`` of
    the limit (``g_ok`` if no step meets it).
    """
    from scipy.optimize import brentq

    x0, x1 = math.log(g_ok), math.log(g_bad)
    f0, f1 = slack(g_ok), slack(g_bad)
    if f0 < 0.0 or f1 >= 0.0:
        raise ValueError(f"slack({g_ok:g}) = {f0:g} must be >= 0 and "
                         f"slack({g_bad:g}) = {f1:g} < 0")
    x = brentq(lambda t: slack(math.exp(t)), x0, x1, xtol=0.5 * _G_RTOL,
               rtol=4 * np.finfo(float).eps)
    for step in (0.0, 0.5, 1.0, 2.0, 4.0, 8.0):
        xs = x - step * _G_RTOL
        if xs <= x0:
            break
        if slack(math.exp(xs)) >= 0.0:
            return math.exp(xs)
    return g_ok


def _watched_limit(margins_at, items, g, r, binding, lo, req, settle):
    """Step (3) of the design: meet ``req`` at every item, lowering ``g``.

    ``margins_at(item, g, delay_samples=True)`` gives the margins of one
    item (a grid force, or an operator-force pair of a box); the bracket's
    evaluations pass ``delay_samples=False`` (:func:`analysis.margins.margins`:
    the whole-sample delay check, which no requirement reads, can cost
    minutes a call), the design's own margins are full.  Where one fails at ``g``, the worst
    failing item joins the watched set, ``g`` is halved until the watched
    items are met, the limit between is bracketed by :func:`_bracket_limit`
    and the design is redone below it by ``settle(g_lim) -> (g, r)``; every
    item is re-checked and the set grows until none fails.

    Returns
    -------
    tuple or None
        ``(g, r, binding, names, ms)``: the design, the requirements that
        failed on the way and the margins at ``g``; ``names`` alone (a set)
        when nothing at or above ``lo`` meets them.
    """
    ms = [margins_at(it, g) for it in items]
    watch, names = [], set()
    for _ in range(len(items)):
        slacks = [_slack(m, req) for m in ms]
        if min(slacks) >= 0.0:
            break
        worst_i = int(np.argmin(slacks))
        names |= set(_meets(ms[worst_i], req))
        if worst_i not in watch:
            watch.append(worst_i)

        def slack(gv):
            # the bracket reads the gain, phase and delay margins only: no
            # whole-sample delay check (margins(delay_samples=False))
            return min(_slack(margins_at(items[i], gv, False), req) for i in watch)

        g_bad, g_ok = g, g
        for _ in range(60):  # halve until the watched items are met
            g_ok = 0.5 * g_ok
            if (lo > 0 and g_ok < lo) or slack(g_ok) >= 0.0:
                break
            g_bad = g_ok
        if (lo > 0 and g_ok < lo) or slack(g_ok) < 0.0:
            return names
        g_lim = _bracket_limit(slack, g_ok, g_bad)
        g, r = settle(g_lim)
        binding = sorted(names)[0] if abs(g - g_lim) <= 1e-6 * g_lim \
            else "convergence"
        ms = [margins_at(it, g) for it in items]
    return g, r, binding, names, ms


def _margins_at(task, user, kw, force, g, delay_samples=True):
    from ..margins import margins
    from ..stability import StabilityWarning

    fixed = {k: v for k, v in kw.items() if k not in ("k_d", "force")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        # vfstab's checked figures only: python-control's cross-check (import
        # ~2.4 s, disk margins ~0.3 s a call) changes no number of the design
        return margins(task, user, k_d=float(g / (1.0 + g)),
                       force=float(force), python_control=False,
                       delay_samples=delay_samples, **fixed)


def _gm_feasible_pieces(task, user, kw, forces, gm, proof=None, sets=None):
    """Intervals of ``g`` meeting the two-sided gain margin at every force.

    ``proof`` (a list, optional) collects the ``certified`` flag of every
    stable set used (an operator box may be a sampled, uncertified set);
    ``sets`` (a list, optional) the stable sets themselves, one per force.
    """
    from ..stability import StabilityWarning, stable_kd_intervals

    fixed = {k: v for k, v in kw.items() if k not in ("k_d", "force")}
    pieces = None
    for F in forces:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)
            sset = shared(stable_kd_intervals, task, user, force=float(F), **fixed)
        if proof is not None:
            proof.append(bool(getattr(sset, "certified", False)))
        if sets is not None:
            sets.append(sset)
        here = []
        for lo, hi in sset.intervals:
            g_lo = lo / (1.0 - lo)
            g_hi = math.inf if hi >= 1.0 else hi / (1.0 - hi)
            a, b = gm * g_lo, g_hi / gm
            if b > a:
                here.append((a, b))
        if pieces is None:
            pieces = here
        else:
            pieces = [(max(a, c), min(b, d)) for a, b in pieces
                      for c, d in here if min(b, d) > max(a, c)]
        if not pieces:
            return []
    return sorted(pieces)


def _minimise_rho(task, user, kw, rho_forces, lo, hi, rho=None):
    """``g`` in ``[lo, hi]`` minimising the worst-case spectral radius
    (``rho(task, user, kw, forces, g)``, default :func:`_rho`, array (G, F))."""
    from scipy.optimize import minimize_scalar

    rho_fn = rho or _rho

    lo_eff = lo if lo > 0 else hi * 1e-6
    grid = np.geomspace(lo_eff, hi, _G_GRID)
    worst = np.max(rho_fn(task, user, kw, rho_forces, grid), axis=1)
    i = int(np.argmin(worst))
    best_g, best_r = float(grid[i]), float(worst[i])
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if b > a:
        def f(x):
            return float(np.max(rho_fn(task, user, kw, rho_forces,
                                     np.array([math.exp(x)]))))

        res = minimize_scalar(f, bounds=(math.log(a), math.log(b)),
                              method="bounded", options={"xatol": 1e-12})
        if float(res.fun) < best_r:
            best_g, best_r = math.exp(float(res.x)), float(res.fun)
    # the ends are candidates too (the minimum may sit on a constraint)
    r_hi = float(np.max(rho_fn(task, user, kw, rho_forces, np.array([hi]))))
    if r_hi <= best_r:
        best_g, best_r = hi, r_hi
    return best_g, best_r


def _check_min_gain_margin(min_gain_margin):
    """ValueError unless ``min_gain_margin`` is a real number (not a bool)
    in [1, inf): the gain-margin requirement of a design search."""
    if isinstance(min_gain_margin, bool) or \
            not isinstance(min_gain_margin, numbers.Real) or \
            not (1.0 <= float(min_gain_margin) < math.inf):
        raise ValueError(
            f"min_gain_margin={min_gain_margin!r} is outside [1, inf)")


def _requirements(kw, force_range, min_gain_margin, min_phase_margin_deg,
                  min_delay_margin_s, n_forces):
    """Checked ``(F_min, F_max, requirements, n_forces)`` of :func:`recommend_kd`
    (``ValueError`` naming a bad argument)."""
    if force_range is None:
        F0 = float(kw["force"])
        force_range = (0.5 * F0, 2.0 * F0)
    try:
        F1, F2 = (float(v) for v in force_range)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"force_range={force_range!r} must be a pair (F_min, F_max)"
        ) from exc
    if not (0.0 < F1 <= F2 < math.inf):
        raise ValueError(
            f"force_range=({F1:g}, {F2:g}) must satisfy 0 < F_min <= F_max")
    _check_min_gain_margin(min_gain_margin)
    if min_phase_margin_deg is not None and (
            isinstance(min_phase_margin_deg, bool) or
            not isinstance(min_phase_margin_deg, numbers.Real) or
            not (0.0 <= float(min_phase_margin_deg) < 180.0)):
        raise ValueError(
            f"min_phase_margin_deg={min_phase_margin_deg!r} is outside "
            f"[0, 180) deg (or None)")
    if min_delay_margin_s is not None and (
            isinstance(min_delay_margin_s, bool) or
            not isinstance(min_delay_margin_s, numbers.Real) or
            not (0.0 <= float(min_delay_margin_s) < math.inf)):
        raise ValueError(
            f"min_delay_margin_s={min_delay_margin_s!r} is outside "
            f"[0, inf) s (or None)")
    from models._checks import check_int

    n_forces = check_int(n_forces, "n_forces", 2, MAX_FORCES)
    req = dict(
        min_gain_margin=float(min_gain_margin),
        min_phase_margin_deg=None if min_phase_margin_deg is None
        else float(min_phase_margin_deg),
        min_delay_margin_s=None if min_delay_margin_s is None
        else float(min_delay_margin_s),
    )
    return F1, F2, req, n_forces


#: Controller keywords that a range makes a design variable (delegated to
#: :func:`analysis.controller_design.recommend_controller`).
_CONTROLLER_VARIABLES = ("force_filter_hz", "virtual_mass", "velocity_bandwidth_hz")


@in_design_scope
def recommend_kd(task, user, *, force_range=None, min_gain_margin=2.0,
                 min_phase_margin_deg=45.0, min_delay_margin_s=None,
                 n_forces=9, **params):
    """Fastest ``k_d`` meeting margin requirements over a force range.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    force_range : (float, float), optional
        ``(F_min, F_max)``, ``0 < F_min <= F_max`` (N; N m for the cone).
        Default: 0.5 and 2 times the nominal force of
        :func:`models.params.paper_design`.
    min_gain_margin : float, optional
        Required factor (>= 1) on the fixture loop gain to instability,
        upward, and downward (``lower_gain_margin <= 1/min_gain_margin``)
        where a lower instability exists.
    min_phase_margin_deg : float or None, optional
        Required phase margin (deg), None for no requirement.
    min_delay_margin_s : float or None, optional
        Required delay margin (s), None for no requirement.
    n_forces : int, optional
        Grid forces (in ``[2,`` :data:`MAX_FORCES` ``]``, linearly spaced,
        ends included) on which the margins are checked with
        :func:`analysis.margins`.
    **params
        Other keywords of :func:`symbolic.closed_loop` (not ``k_d`` nor
        ``force``); defaults from :func:`models.params.paper_design`.  The
        operator's keywords of :data:`analysis.robust.BOX_KEYWORDS` may be
        ranges ``(lo, hi)``: the design then meets the requirements for
        every operator in the box (:func:`analysis.boxdesign.robust_recommend_kd`;
        gain margins from the robust sets, certified on the tick-rate loop;
        phase and delay margins sampled, NOT proved).  One of
        ``force_filter_hz``, ``virtual_mass``, ``velocity_bandwidth_hz`` as
        a range ``(lo, hi)`` makes it a design variable beside ``k_d``: the
        call is delegated to
        :func:`analysis.controller_design.recommend_controller` (same
        requirements and forces; its other keywords in ``params``), which
        returns a :class:`analysis.controller_design.ControllerDesign`
        (the setting, the transparency cost, and ``.design``, this
        function's result at the recommended setting).

    Returns
    -------
    KdDesign
        The design, its worst-case margins and convergence
        (:class:`analysis.boxdesign.RobustKdDesign` over a box).

    Raises
    ------
    ValueError
        For bad requirement or range values (named).
    TypeError
        For unknown keywords, ``k_d`` or ``force``.

    Notes
    -----
    Method.  (1) The two-sided gain-margin requirement at every grid force
    gives exact intervals of ``g`` from :func:`analysis.stable_kd_intervals`
    (a gain margin is a factor on ``g``).  (2) In each interval the
    worst-case settling time of the fixture's error over ``_RHO_FORCES``
    forces is minimised (log grid, then a bounded scalar search): the 1 %
    settling time of the measured error's step response to the fixture's
    reference offset, from the modal envelope with each closed-loop root
    weighted by its residue (:func:`_settle_radius`; a root the fixture loop
    neither excites nor sees, such as a factor of the characteristic
    polynomial that ``k_d`` does not move, has residue 0 and does not
    count; the worst spectral radius over every root is reported beside it,
    ``spectral_radius``).  (3) Phase and delay margins
    at the candidate are checked with :func:`analysis.margins` at every grid
    force; if one fails, the largest ``g`` below the candidate where the
    failing forces meet it is found by :func:`scipy.optimize.brentq` on
    ``log g`` (relative 1e-8, returned on the met side), assuming
    the margins decrease as the loop gain grows; the minimisation is redone
    below that limit and the final design is re-checked at every grid
    force (``feasible`` reports the re-check).

    Examples
    --------
    See the module docstring.
    """
    ctrl = [k for k in _CONTROLLER_VARIABLES if isinstance(params.get(k), (tuple, list))]
    if ctrl:
        # a controller element as a design variable (issue 13): delegated
        from ..controller_design import recommend_controller

        if len(ctrl) > 1:
            raise TypeError(f"recommend_kd() takes one controller range at a time "
                            f"(got {ctrl})")
        return recommend_controller(task, user, force_range=force_range,
                                    min_gain_margin=min_gain_margin,
                                    min_phase_margin_deg=min_phase_margin_deg,
                                    min_delay_margin_s=min_delay_margin_s,
                                    n_forces=n_forces, **params)
    if any(isinstance(v, (tuple, list)) for v in params.values()):
        # an operator box: the worst case over it (a range on a keyword that
        # takes none is refused there, naming it)
        from ..boxdesign import robust_recommend_kd

        return robust_recommend_kd(task, user, force_range=force_range,
                                   min_gain_margin=min_gain_margin,
                                   min_phase_margin_deg=min_phase_margin_deg,
                                   min_delay_margin_s=min_delay_margin_s,
                                   n_forces=n_forces, **params)
    kw = _design_keywords(task, user, params, "recommend_kd")
    F1, F2, req, n_forces = _requirements(kw, force_range, min_gain_margin,
                                          min_phase_margin_deg, min_delay_margin_s,
                                          n_forces)
    forces = np.unique(np.linspace(F1, F2, int(n_forces)))
    rho_forces = np.unique(np.concatenate(
        [forces, np.linspace(F1, F2, _RHO_FORCES)]))
    dt = _closed(task, user, **dict(kw, k_d=0.0, force=F2)).dt
    common = dict(task=task, user=user, force_range=(F1, F2),
                  forces=tuple(map(float, forces)), requirements=req, dt=dt)

    def infeasible(reason):
        return KdDesign(k_d=None, feasible=False, reason=reason, binding=None,
                        spectral_radius=math.nan, worst_rho_force=math.nan,
                        convergence_time_s=math.inf, gain_margin=math.nan,
                        phase_margin_deg=math.nan, delay_margin_s=math.nan,
                        lower_gain_margin=None, **common)

    if np.all(_unit_gain(task, user, kw, forces) == 0):
        return infeasible("no fixture loop: the loop gain a = c (1 - c_tau) "
                          "F s g is zero (c_tau = 1)")
    certified = []
    pieces = _gm_feasible_pieces(task, user, kw, forces,
                                 req["min_gain_margin"], proof=certified)
    if not pieces:
        return infeasible(
            f"no k_d is stable with gain margin >= "
            f"{req['min_gain_margin']:g} at every force in [{F1:g}, {F2:g}]")
    # (2) fastest design per piece under the gain-margin limits
    best = None
    for lo, hi in pieces:
        hi_eff = hi if math.isfinite(hi) else (lo if lo > 0 else 1.0) * 1e6
        g, r = _minimise_rho(task, user, kw, rho_forces, lo, hi_eff, rho=_settle_radius)
        if best is None or r < best[1]:
            best = (g, r, lo, hi_eff)
    g, r, lo, hi = best
    binding = "gain margin" if abs(g - hi) <= 1e-9 * hi else "convergence"
    if binding == "gain margin" and lo > 0 and abs(g - lo) <= 1e-9 * lo:
        binding = "lower gain margin"
    # (3) phase / delay margins at every grid force; where one fails, the
    # limit is located at the worst failing force, the design redone below
    # it, and every force re-checked (the set of watched forces grows).
    out = _watched_limit(
        lambda F, gv, samples=True: _margins_at(task, user, kw, F, gv, samples),
        list(forces), g, r,
        binding, lo, req,
        lambda g_lim: _minimise_rho(task, user, kw, rho_forces, lo, g_lim,
                                    rho=_settle_radius))
    if isinstance(out, set):
        return infeasible(f"{', '.join(sorted(out))} not met at any tested k_d "
                          f"below the gain-margin limit")
    g, r, binding, names, ms = out
    # final verification at every grid force
    fails = {n for m in ms for n in _meets(m, req)}
    rho_all = _rho(task, user, kw, rho_forces, np.array([g]))[0]
    j = int(np.argmax(rho_all))
    r = float(rho_all[j])
    r_settle = float(np.max(_settle_radius(task, user, kw, rho_forces, np.array([g]))[0]))

    def worst(attr, fn):
        vals = [(getattr(m, attr), F) for m, F in zip(ms, forces)
                if getattr(m, attr) is not None]
        if not vals:
            return None, math.nan
        v, F = fn(vals, key=lambda t: t[0])
        return float(v), float(F)

    gm_v, gm_F = worst("gain_margin", min)
    pm_v, pm_F = worst("phase_margin_deg", min)
    dm_v, dm_F = worst("delay_margin_s", min)
    lg_v, lg_F = worst("lower_gain_margin", max)
    worst_force = dict(gain_margin=gm_F, phase_margin_deg=pm_F,
                       delay_margin_s=dm_F, lower_gain_margin=lg_F)
    at_max = all(F == float(forces[-1]) or not math.isfinite(F) or
                 (v is not None and math.isinf(v))
                 for v, F in ((gm_v, gm_F), (pm_v, pm_F), (dm_v, dm_F)))
    feasible = not fails
    reason = (f"meets every requirement at the {forces.size} grid forces; "
              f"limited by {binding}") if feasible else (
        f"re-check failed: {', '.join(sorted(fails))}")
    # proved only when every verdict behind the design is (a stable set not
    # certified, or a grid force's margins not proved, leave it NOT proved)
    n_unc = sum(not c for c in certified)
    n_unp = sum(not bool(getattr(m, "proved", False)) for m in ms)
    proved = bool(feasible and certified and not n_unc and ms and not n_unp)
    if proved:
        proof = (f"proved: the {len(certified)} gain-margin stable sets certified and the "
                 f"margins proved at the {len(ms)} grid forces")
    else:
        why = [w for w, n in ((f"{n_unc} of {len(certified)} gain-margin stable sets "
                               f"not certified", n_unc),
                              (f"the margins not proved at {n_unp} of {len(ms)} grid "
                               f"forces", n_unp)) if n]
        proof = "NOT proved: " + ("; ".join(why) if why else "the re-check failed")
    return KdDesign(
        k_d=float(g / (1.0 + g)), feasible=feasible, reason=reason,
        binding=binding, spectral_radius=r,
        worst_rho_force=float(rho_forces[j]),
        convergence_time_s=_t99(r, dt),
        gain_margin=gm_v, phase_margin_deg=pm_v, delay_margin_s=dm_v,
        lower_gain_margin=lg_v, worst_force=worst_force, margins=tuple(ms),
        worst_case_at_max_force=bool(at_max), settling_time_s=_t99(r_settle, dt),
        objective=OBJECTIVE, proved=proved, proof=proof, **common)
