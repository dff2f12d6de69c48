r"""Controller settings as design variables: filter, virtual mass, velocity loop.

The operator's arm can destabilise the admittance loop on its own (issue 13:
the paper's cooperative cone with the van Beek 2015 arm has spectral radius
1.789 at every ``k_d``).  A force-sensor low-pass (``force_filter_hz``) or a
rendered inertia (``virtual_mass``) or a slower velocity loop
(``velocity_bandwidth_hz``) stabilise it, at a cost in transparency: the
tool answers the operator's force more slowly.  :func:`recommend_controller`
scans one of the three over a range, finds where the margin requirements of
:func:`analysis.design.recommend_kd` can be met, and tabulates the cost
(:func:`analysis.design.recommend_kd` delegates here when one of the three
is given as a range).

Feasibility at a setting
------------------------
A setting is *feasible* when some ``k_d`` is stable with the two-sided gain
margin ``min_gain_margin`` at every grid force (the exact stable ``k_d`` sets
of :func:`analysis.stable_kd_intervals`, intersected as in
:func:`analysis.design.recommend_kd`); with ``k_d`` given, when that ``k_d``
is.  The boundary between a feasible and an infeasible grid value is located
by bisection on ``log`` of the variable (relative ``_VAR_RTOL``).  With
``min_gain_margin=1``, one force and ``k_d`` given, the boundary is a
crossing of :func:`analysis.stable_intervals` over the same parameter
(tested).  Phase and delay margins are checked only by the full
:func:`analysis.design.recommend_kd` run at the recommended setting.

Transparency cost
-----------------
Along the preferred direction ``D`` the robot's velocity answers the hand
force through the element (:func:`analysis.passivity.hand_port`,
``direction="preferred"``).  The three elements are first-order lags there,
in exact zero-order-hold form

.. math::  \frac{y}{u}(z) = \frac{\beta}{1 - (1 - \beta) z^{-1}},\qquad
           \beta_f = 1 - e^{-2\pi f_c T},\quad
           \beta_m = 1 - e^{-T/(m_v c)},\quad
           \alpha_v = 1 - e^{-2\pi f_v T}

(DERIVATION.md section 13).  The cost at an operator frequency ``f_op`` is
the port's magnitude with the element over the one without,
``|Y(f_op)| / |Y_0(f_op)|`` (from :func:`analysis.passivity.port_response`;
equal to ``|beta / (1 - (1 - beta) e^{-j w T})|``, tested), and the force
factor ``|Y_0| / |Y|``: how much more force moves the tool at the same
velocity amplitude.  Over an operator band (``operator_band_hz``) the cost
is the worst (smallest) ratio on a log grid of the band.  For a virtual
mass also the force ``m_v a`` (N, or N m on the cone) to reach the
acceleration ``a`` (m/s^2, rad/s^2), beyond the damper's.

On the cone the velocity loop is a base-frame lag that turns with the tool;
its component along ``D`` is not derived (:func:`analysis.passivity.hand_port`
refuses it), so there the cost is taken on the error-direction port at
``k_d = 0`` (the pure admittance ``c c_tau`` through the 2-D turning lag),
and ``cost_direction`` says so.
"""

from __future__ import annotations

import math
import numbers
import warnings

import numpy as np

from ._memo import in_design_scope
from .controller_results import ControllerDesign, FixedKdDesign

__all__ = ["ControllerDesign", "FixedKdDesign", "recommend_controller", "lag_magnitude"]

#: Relative accuracy of the located feasibility boundary (on the variable).
_VAR_RTOL = 1e-4

#: The design variables.
_VARIABLES = ("force_filter_hz", "virtual_mass", "velocity_bandwidth_hz")

#: Frequencies of an operator band (log grid, ends included).
_BAND_POINTS = 21

#: Largest number of grid values.
MAX_VALUES = 41


def lag_magnitude(beta, omega, T):
    r"""``|beta / (1 - (1 - beta) e^{-j omega T})|``: the ZOH lag's gain.

    Parameters
    ----------
    beta : float
        Lag coefficient in (0, 1] (``1`` = no lag).
    omega : float
        Frequency (rad/s).
    T : float
        Tick (s).

    Returns
    -------
    float
        Magnitude (1 at ``omega = 0``).

    Examples
    --------
    >>> round(lag_magnitude(1.0, 10.0, 1 / 300), 12)
    1.0
    """
    return float(abs(beta / (1.0 - (1.0 - beta) * np.exp(-1j * omega * T))))


def _fixed_kd_design(task, user, kw, k_d, forces, req):
    """:class:`FixedKdDesign` of ``k_d`` at every grid force (over a box: the
    robust margins, :func:`analysis.robust.robust_margins`)."""
    from .margins import margins
    from .stability import StabilityWarning

    fixed = {k: v for k, v in kw.items() if k not in ("k_d", "force")}
    box = {k: tuple(v) for k, v in fixed.items() if isinstance(v, (tuple, list))}
    ms, worst, fails = [], {}, []
    vals = dict(gain_margin=math.inf, phase_margin_deg=math.inf, delay_margin_s=math.inf)
    lower = dict(phase_margin_deg=math.inf, delay_margin_s=math.inf)  # proved bounds
    rotation = dict(phase_margin_deg=True, delay_margin_s=True)  # proved at every force
    lgm, rho, certified = None, -math.inf, True
    for F in forces:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)
            warnings.simplefilter("ignore", UserWarning)
            m = margins(task, user, k_d=float(k_d), force=float(F),
                        **({"certify_disk": False} if box else {"python_control": False}),
                        **fixed)
        ms.append(m)
        rho = max(rho, float(m.spectral_radius))
        # stable but not verified (a NOT certified box set, or eigenvalues only):
        # kept, and labelled NOT certified, as the scan's feasibility is
        cert = bool(m.verified) and bool(getattr(m, "certified", True)) and \
            getattr(m, "proved", None) is not False  # a point design's end band
        certified &= cert
        if not m.stable:
            fails.append(f"k_d = {k_d:g} not stable at force {F:g}"
                         + (" for every operator in the box" if box else ""))
            continue
        for key in lower:  # over a box: the certified worst-case brackets
            if box:
                b = getattr(m, {"phase_margin_deg": "phase_margin_bounds",
                                "delay_margin_s": "delay_margin_bounds"}[key], None)
                ok = bool(getattr(m, "proved", {}).get(key)) and b is not None
                rotation[key] &= ok
                v = getattr(m, key)
                lo = (float(b[0]) if ok else -math.inf) if v is not None else math.inf
            else:
                v = getattr(m, key)
                lo = math.inf if v is None else float(v)
            lower[key] = min(lower[key], lo)
        for key in vals:
            v = getattr(m, key)
            v = math.inf if v is None else float(v)
            if v < vals[key]:
                vals[key] = v
                if box:
                    op = (m.gain_margin_operator if key == "gain_margin"
                          else m.worst_operator.get(key))
                    how = (("certified" if cert else "NOT certified")
                           if key == "gain_margin" else "sampled")
                else:
                    op, how = {}, ("exact" if cert else "NOT certified")
                worst[key] = dict(operator=dict(op or {}), force=float(F), value=v,
                                  how=how)
        lv = m.lower_gain_margin
        if lv is not None and math.isfinite(lv) and lv > 0 and (lgm is None or lv > lgm):
            lgm = float(lv)
    if not fails:
        if vals["gain_margin"] < req["min_gain_margin"] * (1 - 1e-9):
            fails.append(f"gain margin {vals['gain_margin']:.4g} < {req['min_gain_margin']:g}")
        if lgm is not None and 1.0 / lgm < req["min_gain_margin"] * (1 - 1e-9):
            fails.append(f"lower gain margin 1/{1 / lgm:.4g} < {req['min_gain_margin']:g}")
        for key, label in (("phase_margin_deg", "phase margin"),
                           ("delay_margin_s", "delay margin")):
            need = req.get(f"min_{key}")
            if need is not None and vals[key] < need:
                fails.append(f"{label} {vals[key]:.4g} < {need:g}")
    if box:  # a margin proved at every force (analysis.robust_rotation) says so
        for key in lower:
            if key in worst and rotation[key] and certified:
                worst[key]["how"] = "certified"
                worst[key]["lower_bound"] = lower[key]
    # a requirement is proved when its proved lower bound meets it
    sampled_req = box and any(
        req.get(f"min_{key}") is not None and not (
            rotation[key] and certified and lower[key] >= req[f"min_{key}"])
        for key in lower)
    feasible = not fails
    proved = bool(feasible and certified and not sampled_req)
    reason = (("meets every requirement at the given k_d at the "
               f"{len(forces)} grid forces" + (" for every operator in the box" if box
                                                else "")
               + ("" if proved else " (NOT proved: "
                  + ("sets NOT certified" if not certified else
                     "a phase/delay margin not proved for the box") + ")"))
              if feasible else "; ".join(fails))
    return FixedKdDesign(k_d=float(k_d), feasible=feasible, binding="given k_d",
                         reason=reason, gain_margin=vals["gain_margin"],
                         lower_gain_margin=lgm, phase_margin_deg=vals["phase_margin_deg"],
                         delay_margin_s=vals["delay_margin_s"], spectral_radius=rho,
                         certified=certified, proved=proved, forces=tuple(map(float, forces)),
                         worst_operator=worst, margins=tuple(ms), box=box)


def _pieces(task, user, kw, forces, gm, proof):
    """``k_d`` intervals meeting the two-sided gain margin at every force, and
    the ``k_d`` intervals stable at every force.

    :func:`analysis.design._gm_feasible_pieces` (a gain margin is a factor
    on ``g = k_d / (1 - k_d)``) mapped back to ``k_d``; ``proof`` (a list)
    collects the ``certified`` flag of every stable set used (an operator
    box may be a sampled, uncertified set).  The stable intervals are the
    intersection of the same sets (those of the forces the gain-margin
    search stopped before are computed too).

    Returns
    -------
    (tuple, tuple)
        ``(gm_pieces, stable_pieces)``, each a tuple of ``(lo, hi)`` in ``k_d``.
    """
    from .design import _gm_feasible_pieces

    sets = []
    pieces = _gm_feasible_pieces(task, user, kw, forces, gm, proof=proof, sets=sets)
    if len(sets) < len(forces):  # stopped early: the rest for the stable set
        _gm_feasible_pieces(task, user, kw, forces[len(sets):], 1.0, proof=proof,
                            sets=sets)
    stable = None
    for s in sets:
        here = [(float(lo), float(hi)) for lo, hi in s.intervals]
        stable = here if stable is None else [
            (max(a, c), min(b, d)) for a, b in stable for c, d in here
            if min(b, d) > max(a, c)]
    gm_pcs = tuple((a / (1.0 + a), 1.0 if math.isinf(b) else b / (1.0 + b))
                   for a, b in pieces)
    return gm_pcs, tuple(sorted(stable or ()))


def _ok(pieces, k_d):
    if k_d is None:
        return bool(pieces)
    return any(lo < k_d < hi for lo, hi in pieces)


def _margin_labels_text(labels):
    """The note's ``" (phase and delay margins: ...)"`` from the design's
    labels; where the design has neither margin (no sampled operator has a
    gain crossover: the margins are undefined, so none is reported) it says
    so instead of an empty list."""
    got = [f"{k} {v}" for k, v in labels.items() if k in ("phase_margin_deg", "delay_margin_s")]
    if not got:
        return " (phase and delay margins: none, no sampled operator has a gain crossover)"
    return " (phase and delay margins: " + ", ".join(got) + ")"


@in_design_scope
def recommend_controller(task, user, *, force_filter_hz=None,
                         virtual_mass=None, velocity_bandwidth_hz=None,
                         n_values=9, force_range=None,
                         n_forces=3, min_gain_margin=2.0,
                         min_phase_margin_deg=45.0, min_delay_margin_s=None,
                         operator_frequency_hz=2.0, operator_band_hz=None,
                         acceleration=1.0, full_design=True, max_designs=4,
                         n_refine=3, boundary_rtol=_VAR_RTOL, **params):
    """Controller setting (filter, virtual mass or velocity loop) and ``k_d``.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    force_filter_hz, virtual_mass, velocity_bandwidth_hz : (float, float)
        Exactly one: the range ``(lo, hi)``, ``0 < lo < hi``, of the design
        variable (Hz; kg, kg m^2 on the cone; Hz), scanned on a log grid.
        The other two may be given as fixed values in ``params``.
    n_values : int, optional
        Grid values, in [2, MAX_VALUES].
    force_range : (float, float), optional
        As for :func:`analysis.design.recommend_kd` (default 0.5-2 x the
        paper force).
    n_forces : int, optional
        Grid forces for the feasibility of each setting (ends included).
    min_gain_margin, min_phase_margin_deg, min_delay_margin_s
        The requirements of :func:`analysis.design.recommend_kd`.
    operator_frequency_hz : float, optional
        Frequency of the transparency cost (Hz, > 0; default 2 Hz, a
        voluntary hand motion).
    operator_band_hz : (float, float), optional
        A band ``0 < lo <= hi`` (Hz) instead: the cost is the worst ratio
        over it (``_BAND_POINTS`` log-spaced frequencies).
    acceleration : float, optional
        Acceleration of the inertial force ``m_v a`` (m/s^2, rad/s^2 cone).
    full_design : bool, optional
        Run :func:`analysis.design.recommend_kd` (every requirement, fastest
        ``k_d``; over a box :func:`analysis.boxdesign.robust_recommend_kd`)
        at the candidate settings, cheapest first (10-70 s each on the cone,
        about 2 min over the path's 0.5-3 kg arm box at load 6), and
        recommend the cheapest whose design meets every requirement.
    max_designs : int, optional
        Most candidates (feasible grid values and boundary ends, cheapest
        first) given a full design before giving up (default 4).
    boundary_rtol : float, optional
        Relative accuracy of the located boundaries, in [1e-8, 0.1]
        (default ``_VAR_RTOL`` = 1e-4; each halving is one set of stable
        sets, seconds over a box).
    n_refine : int, optional
        Bisection steps on ``log`` of the variable between the cheapest
        failed candidate and the recommended one, each a full design
        (default 3: the least-cost setting to a factor ``(v_2/v_1)^(1/8)``).
    **params
        Keywords of :func:`symbolic.closed_loop` (the arm keywords among
        them); ``k_d`` makes feasibility "this ``k_d`` meets the gain
        margin", and the full design is the margins of that ``k_d``
        (:class:`FixedKdDesign`; over a box the robust margins).  A keyword of
        :data:`analysis.robust.BOX_KEYWORDS` given as a range ``(lo, hi)``
        (an operator box) makes feasibility and the design "for every
        operator in the box": stability and gain margins from the robust
        sets (``certified`` when every one is proved: Edge Theorem, branch
        and bound, or whatever :func:`analysis.robust.robust_stable_kd`
        proves them by), phase and delay margins the worst over the box's
        sampled operators (NOT proved); ``proof`` labels each item.

    Returns
    -------
    ControllerDesign

    Raises
    ------
    ValueError
        Bad ranges or values (named).
    TypeError
        Not exactly one design variable, or an unknown keyword.
    """
    from models._checks import check_int

    from .design import _design_keywords, recommend_kd
    from .design.recommend import _check_min_gain_margin

    given = {k: v for k, v in (("force_filter_hz", force_filter_hz),
                               ("virtual_mass", virtual_mass),
                               ("velocity_bandwidth_hz", velocity_bandwidth_hz))
             if v is not None}
    if len(given) != 1:
        raise TypeError("recommend_controller() needs exactly one of "
                        f"force_filter_hz=(lo, hi), virtual_mass=(lo, hi) or "
                        f"velocity_bandwidth_hz=(lo, hi); "
                        f"got {sorted(given) or 'none'}")
    (var, rng), = given.items()
    try:
        lo, hi = (float(v) for v in rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{var}={rng!r} must be a pair (lo, hi)") from exc
    if not (0.0 < lo < hi < math.inf):
        raise ValueError(f"{var}=({lo:g}, {hi:g}) must satisfy 0 < lo < hi")
    for name, val in (("operator_frequency_hz", operator_frequency_hz),
                      ("acceleration", acceleration)):
        if isinstance(val, bool) or not isinstance(val, numbers.Real) or \
                not (0.0 < float(val) < math.inf):
            raise ValueError(f"{name}={val!r} is outside (0, inf)")
    band = None
    if operator_band_hz is not None:
        try:
            band = tuple(float(v) for v in operator_band_hz)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"operator_band_hz={operator_band_hz!r} must be a pair "
                             f"(lo, hi) of frequencies (Hz)") from exc
        if len(band) != 2 or not (0.0 < band[0] <= band[1] < math.inf):
            raise ValueError(f"operator_band_hz={operator_band_hz!r} must satisfy "
                             f"0 < lo <= hi (Hz)")
    n_values = check_int(n_values, "n_values", 2, MAX_VALUES)
    max_designs = check_int(max_designs, "max_designs", 1, MAX_VALUES)
    n_refine = check_int(n_refine, "n_refine", 0, 20)
    if isinstance(boundary_rtol, bool) or not isinstance(boundary_rtol, numbers.Real) or \
            not (1e-8 <= float(boundary_rtol) <= 0.1):
        raise ValueError(f"boundary_rtol={boundary_rtol!r} is outside [1e-8, 0.1]")
    n_forces = check_int(n_forces, "n_forces", 1, 200)
    _check_min_gain_margin(min_gain_margin)
    k_d = params.pop("k_d", None)
    if k_d is not None and not (0.0 <= float(k_d) < 1.0):
        raise ValueError(f"k_d={k_d!r} is outside [0, 1)")
    kw = _design_keywords(task, user, params, "recommend_controller")
    if force_range is None:
        F0 = float(kw["force"])
        force_range = (0.5 * F0, 2.0 * F0)
    F1, F2 = (float(v) for v in force_range)
    if not (0.0 < F1 <= F2 < math.inf):
        raise ValueError(
            f"force_range=({F1:g}, {F2:g}) must satisfy 0 < F_min <= F_max")
    forces = np.unique(np.linspace(F1, F2, int(n_forces)))
    gm = float(min_gain_margin)
    values = np.geomspace(lo, hi, int(n_values))

    from .robust import is_box, split_box

    box = is_box(kw)
    proof = []
    scanned = {}  # value -> (gm pieces, stable pieces), every evaluated value

    def pieces_at(v):
        v = float(v)
        if v not in scanned:
            scanned[v] = _pieces(task, user, dict(kw, **{var: v}), forces, gm, proof)
        return scanned[v][0]

    pcs = [pieces_at(v) for v in values]
    ok = [_ok(p, k_d) for p in pcs]
    bounds, bound_ends = [], []
    for i in range(values.size - 1):
        if ok[i] == ok[i + 1]:
            continue
        a, b = math.log(values[i]), math.log(values[i + 1])
        fa = ok[i]
        va, vb = float(values[i]), float(values[i + 1])
        while b - a > float(boundary_rtol):
            m = 0.5 * (a + b)
            vm = math.exp(m)
            if _ok(pieces_at(vm), k_d) == fa:
                a, va = m, vm
            else:
                b, vb = m, vm
        bounds.append(math.exp(0.5 * (a + b)))
        bound_ends.append(va if fa else vb)  # the evaluated feasible end
    # transparency cost along D (the hand port, preferred direction)
    from .passivity import hand_port, port_response

    if band is None:
        freqs = np.array([float(operator_frequency_hz)])
    else:
        freqs = np.geomspace(band[0], band[1], _BAND_POINTS if band[1] > band[0] else 1)
    w = 2.0 * math.pi * freqs
    # the port does not depend on the operator (hand_port: the arm is the
    # termination), so a box's ranges are left out of it
    port_kw = {k: v for k, v in kw.items()
               if not isinstance(v, (tuple, list))}
    port_kw["k_d"] = kw["k_d"] if k_d is None else float(k_d)
    direction = "preferred"
    if task == "rcm" and (var == "velocity_bandwidth_hz"
                          or port_kw.get("velocity_bandwidth_hz") is not None):
        # the turning lag's D-component is not derived: the error direction
        # at k_d = 0 (the pure admittance through the 2-D lag)
        direction = "normal"
        port_kw["k_d"] = 0.0

    def mag(**extra):
        p = hand_port(task, user, direction=direction, **dict(port_kw, **extra))
        return np.abs(np.ravel(port_response(p, w)))

    y0 = mag()  # without the element (kw holds its default)
    cost_cache = {}

    def cost(v):
        """(worst ratio |Y|/|Y0|, its frequency) at setting ``v``."""
        v = float(v)
        if v not in cost_cache:
            rr = mag(**{var: v}) / y0
            j = int(np.argmin(rr))
            cost_cache[v] = (float(rr[j]), float(freqs[j]))
        return cost_cache[v]

    ratio = [cost(v)[0] for v in values]
    at = [cost(v)[1] for v in values]
    factor = [1.0 / r for r in ratio]
    inertial = (tuple(float(v) * float(acceleration) for v in values)
                if var == "virtual_mass" else None)
    # candidates of least cost: the feasible grid values and the feasible
    # ends of the located boundaries, cheapest (largest ratio) first
    cands = sorted({float(values[i]) for i in range(values.size) if ok[i]}
                   | set(bound_ends), key=lambda v: (-cost(v)[0], v))
    rec = cands[0] if cands else None
    design, tried = None, []
    req = dict(min_gain_margin=gm, min_phase_margin_deg=min_phase_margin_deg,
               min_delay_margin_s=min_delay_margin_s)
    if full_design and cands:
        dparams = dict(params)

        def full(v):
            if k_d is not None:  # the given k_d's margins at this setting
                d = _fixed_kd_design(task, user, dict(kw, **{var: float(v)}), k_d,
                                     forces, req)
            else:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    d = recommend_kd(task, user, force_range=(F1, F2), min_gain_margin=gm,
                                     min_phase_margin_deg=min_phase_margin_deg,
                                     min_delay_margin_s=min_delay_margin_s,
                                     n_forces=max(int(n_forces), 2),
                                     **dict(dparams, **{var: float(v)}))
            tried.append(dict(value=float(v), feasible=bool(d.feasible), k_d=d.k_d,
                              binding=d.binding, reason=d.reason,
                              force_factor=1.0 / cost(v)[0]))
            return d

        rec = None
        failed = None  # the cheapest candidate whose full design failed
        for v in cands[:int(max_designs)]:
            d = full(v)
            if d.feasible:
                design, rec = d, float(v)
                break
            failed = float(v)
        if design is not None and failed is not None:
            # least cost between the failed and the feasible candidate: bisect
            # on log(variable) with the full design (n_refine steps)
            a, b = math.log(failed), math.log(rec)
            for _ in range(int(n_refine)):
                m = math.exp(0.5 * (a + b))
                d = full(m)
                if d.feasible:
                    design, rec, b = d, m, math.log(m)
                else:
                    a = math.log(m)
    certified = bool(proof) and all(proof)
    scanned_vals = sorted(scanned)
    if rec is not None and float(rec) not in scanned:
        pieces_at(rec)  # a refined value: its sets too
        scanned_vals = sorted(scanned)
    rec_pieces = scanned.get(rec, ((), ()))
    fixed_kw, box_rng = split_box({k: v for k, v in kw.items()
                                   if k in ("arm_mass", "arm_damping", "arm_stiffness",
                                            "human_gain", "human_delay")}) \
        if box else ({}, {})
    how = "certified" if certified else "NOT certified"
    labels = {"feasibility (stability, gain margin)": how}
    proved = False
    if design is not None:
        if isinstance(design, FixedKdDesign):
            for key, wv in design.worst_operator.items():
                labels[key] = wv["how"] if box else f"exact at the {forces.size} grid forces"
            proved = bool(design.proved)
        elif getattr(design, "worst_operator", None) is not None and box:
            for key, wv in design.worst_operator.items():
                labels[key] = wv["how"]
            proved = bool(design.proved)
        else:
            # the design's own margins too (audit10): each grid force's stable
            # verdict proved (analysis.margins.Margins.proved: verified, and
            # k_d outside its piece's end band), as _fixed_kd_design requires
            ms = tuple(getattr(design, "margins", ()))
            mproved = bool(ms) and all(bool(getattr(m, "proved", False)) for m in ms)
            exact = (f"exact at the {max(int(n_forces), 2)} grid forces" if mproved else
                     "NOT proved (a grid force's margins are not proved)")
            labels.update(gain_margin=how if mproved else exact,
                          phase_margin_deg=exact, delay_margin_s=exact)
            proved = bool(design.feasible and certified and mproved)
    labels["stable_kd"] = how
    note = (f"feasible = some k_d (or the given k_d) is stable with gain "
            f"margin >= {gm:g} at the {forces.size} grid forces in "
            f"[{F1:g}, {F2:g}] (analysis.stable_kd_intervals); the recommended "
            f"setting is the cheapest candidate (feasible grid values and the "
            f"feasible ends of the located boundaries) whose recommend_kd design "
            f"meets every requirement"
            + (f", refined by {int(n_refine)} bisection steps towards the cheaper failed one"
               if any(not t["feasible"] for t in tried) and design is not None else "")
            + ("" if certified else "; some stable set is NOT proved "
               "(sampled operators or undecided sub-boxes): feasibility is not a "
               "guarantee")
            + (f"; operator box {', '.join(f'{k}={tuple(v)}' for k, v in box_rng.items())}"
               ": k_d sets and the design for every operator in the box"
               + (_margin_labels_text(labels) if design is not None else "")
               if box else "; the arm is one operator (a point)")
            + "; the cost is the "
            + ("preferred-direction hand port" if direction == "preferred" else
               "error-direction hand port at k_d = 0 (cone, velocity loop: the "
               "turning lag's D-component is not derived)")
            + (f" at {float(operator_frequency_hz):g} Hz" if band is None else
               f", worst over {band[0]:g}-{band[1]:g} Hz"))
    scan = tuple(dict(value=v, feasible=_ok(scanned[v][0], k_d),
                      kd_pieces=[list(p) for p in scanned[v][0]],
                      stable_kd=[list(p) for p in scanned[v][1]],
                      admittance_ratio=cost(v)[0], force_factor=1.0 / cost(v)[0])
                 for v in scanned_vals)
    return ControllerDesign(
        task=task, user=user, variable=var, values=tuple(map(float, values)),
        feasible=tuple(ok), kd_pieces=tuple(pcs), boundaries=tuple(bounds),
        operator_frequency_hz=float(operator_frequency_hz),
        admittance_ratio=tuple(ratio), force_factor=tuple(factor),
        inertial_force=inertial,
        acceleration=float(acceleration) if inertial is not None else None,
        recommended=rec, design=design, requirements=req, note=note,
        certified=certified, operator_band_hz=band, cost_frequency_hz=tuple(at),
        cost_direction=("preferred" if direction == "preferred" else
                        "normal, k_d = 0"),
        box={k: tuple(v) for k, v in box_rng.items()}, proved=proved, proof=labels,
        stable_kd=tuple(rec_pieces[1]), design_kd_pieces=tuple(rec_pieces[0]),
        recommended_cost=None if rec is None else 1.0 / cost(rec)[0],
        candidates=tuple(tried), scan=scan)
