r"""Gain design for every operator in an impedance box (issue 13).

:func:`analysis.recommend_kd` with a keyword of
:data:`analysis.robust.BOX_KEYWORDS` given as a range ``(lo, hi)``
(``arm_mass=(0.5, 1.5)``, ...) comes here: the recommended ``k_d`` must meet
its gain, phase and delay margin requirements at every grid force for
every operator in the box, and the result says, per requirement, which
operator (and force) sets the worst case and whether that worst case is
certified or sampled.

Method
------
1. *Stability and gain margins, from the robust sets.*  At every grid force
   :func:`analysis.robust.robust_stable_kd` gives the ``k_d`` set stable for
   every operator in the box.  A gain margin is a factor on
   ``g = k_d / (1 - k_d)`` to the first instability, and the piece of the
   robust set holding ``g`` is the intersection of every operator's piece
   holding it, so the worst gain margin over the box is the robust piece's
   upper end over ``g`` (and the worst lower gain margin its lower end):
   the two-sided gain-margin requirement at force ``F`` is
   ``g in [GM g_lo(F), g_hi(F) / GM]``, intersected over the forces, with
   the operator of :attr:`analysis.stability.StableSet.worst` that sets each
   end.  This part is *certified* exactly when every robust set is (the
   Edge Theorem on the tick-rate loop, branch and bound on the lifted
   camera loop); where a set falls back to sampled operators it is NOT
   certified (``certified=False``).
2. *Convergence.*  The worst settling time of the fixture's error over
   the grid forces and the sampled operators (the box's vertices and
   centre, every enumerated human delay) is minimised as in
   :func:`analysis.recommend_kd` (which minimises over 33 forces; here the
   grid forces, a cost of one eigen-decomposition per operator, force and
   gain): each closed-loop root weighted by its residue in the fixture's
   step response (:func:`analysis.design._settle_radius`), so the cone's
   slow arm oscillation with a virtual mass (``|lambda|`` 0.99975-0.99986,
   residue below 1e-3 of the step) does not drive ``k_d`` to 0 as the
   worst spectral radius did; the reported ``spectral_radius`` (every
   root) and ``settling_time_s`` are the worst over the sampled operators
   and 33 forces at the design, lower bounds of the worst over the box.
3. *Phase and delay margins*, with :func:`analysis.margins` at every
   sampled operator and grid force; a failing pair is watched and the
   largest ``g`` meeting it located by :func:`scipy.optimize.brentq` on
   ``log g``, as in :func:`analysis.recommend_kd`.  Then, where the robust
   sets are certified, the worst margins over the WHOLE box at the
   design's ``k_d`` are bracketed at every grid force
   (:func:`analysis.robust_rotation.worst_margins`, every enumerated human
   delay: :func:`analysis.robust_rotation.worst_margins_common`): a proved
   lower end within ``_CERT_RTOL`` (0.1 %) of a real operator's margin.  A
   requirement is proved when the lower end meets it.  Because the sampled
   design sits on the requirement at its binding operator, the design is
   redone aiming ``1 + 2 _CERT_RTOL`` times the requirement at the sampled
   operators (0.09 deg on 45 deg), and an operator whose margin misses the
   requirement (the bracket's upper end, a real operator, possibly inside
   the box) joins the sampled ones and the design is redone (at most
   ``_CERT_ROUNDS`` times).  The cost is the brackets at the final ``k_d``
   (and at each redone one): the note gives the operator cells used.
   Where a set is not certified or a bracket is undecided, the margin is
   the smallest over the sampled operators, an UPPER bound, and NOT proved.

A box whose ranges are all degenerate (``lo == hi``) is the point design
(:func:`analysis.recommend_kd`, tested equal).
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._memo import in_design_scope
from .design import (
    _REQ_RTOL,
    KdDesign,
    _design_keywords,
    _meets,
    _minimise_rho,
    _requirements,
    _watched_limit,
    _rho,
    _RHO_FORCES,
    _settle_radius,
    _t99,
    OBJECTIVE,
)

__all__ = ["MAX_PAIRS", "RobustKdDesign", "robust_recommend_kd", "sampled_operators"]

#: Largest number of (operator, force) pairs :func:`robust_recommend_kd`
#: checks: each is one :func:`analysis.margins` per candidate ``k_d`` (0.03-0.5 s
#: for the paper's loops), and the phase/delay search evaluates the watched
#: pairs a few dozen times; 2000 pairs (e.g. 9 forces x a 4-axis box's 17
#: operators x 13 delay ticks) are some minutes.
MAX_PAIRS = 2000


def sampled_operators(design, box):
    """Vertices and centre of the continuous axes of ``box``, times every
    enumerated ``human_delay`` (whole servo ticks), as a list of dicts.

    Parameters
    ----------
    design : dict
        The model keywords (``servo_period`` for the delay ticks).
    box : dict
        ``{name: (lo, hi)}`` (:func:`analysis.robust.split_box`).
    """
    from .robust import _AXES, _delay_values

    axes = [a for a in _AXES if a in box]
    corners = [dict(zip(axes, c)) for c in itertools.product(*(box[a] for a in axes))]
    if axes:
        corners.append({a: 0.5 * (box[a][0] + box[a][1]) for a in axes})
    delays = _delay_values(design, box)
    return [dict(c, **({} if d is None else {"human_delay": d}))
            for c in corners for d in delays]


@dataclass(frozen=True)
class RobustKdDesign(KdDesign):
    """:class:`analysis.design.KdDesign` over an operator box.

    The inherited fields are the worst case over the box: ``gain_margin``
    and ``lower_gain_margin`` from the robust ``k_d`` sets (worst over every
    operator; proved when :attr:`certified`), ``phase_margin_deg`` and
    ``delay_margin_s`` the smallest found (a real operator's; the certified
    bracket's upper end where it was computed, its lower end in
    :attr:`worst_operator`), ``spectral_radius`` the worst over the sampled
    operators (``margins`` holds their :class:`analysis.margins.Margins`,
    operator by operator, force by force).

    Attributes
    ----------
    box : dict
        ``{name: (lo, hi)}``.
    certified : bool
        Every robust set behind the stability and gain-margin part is
        certified (Edge Theorem, branch and bound); False where one is of
        sampled operators.
    proved : bool
        The design is proved to meet every requirement for every operator
        in the box: ``certified``, feasible, and every phase or delay margin
        requirement met by the proved lower end of its certified bracket.
    operators : tuple of dict
        The sampled operators (vertices and centre, every delay tick).
    worst_operator : dict
        Per margin (``"gain_margin"``, ``"lower_gain_margin"``,
        ``"phase_margin_deg"``, ``"delay_margin_s"``, ``"spectral_radius"``)
        ``{"operator", "force", "value", "how"}``; ``how`` is
        ``"certified"`` (a proved robust set; for the phase and delay
        margins a certified bracket: ``value`` a real operator's margin,
        ``"lower_bound"`` the proved bound), ``"NOT certified"`` (a robust
        set not proved) or ``"sampled"`` (smallest over
        :attr:`operators`, an upper bound of the worst case).
    stable_sets : tuple of analysis.stability.StableSet
        The robust ``k_d`` set at each grid force.
    note : str
        What is proved and what is sampled.
    """

    box: dict = field(default_factory=dict)
    certified: bool = False
    proved: bool = False
    operators: tuple = ()
    worst_operator: dict = field(default_factory=dict)
    stable_sets: tuple = field(default=(), repr=False)
    note: str = ""

    def describe(self):
        """Multi-line printout: verdict, k_d, each margin with its operator."""
        rng = ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in self.box.items())
        if self.k_d is None:
            head = f"no design for every operator in the box ({rng}): {self.reason}"
        else:
            state = ("PROVED for every operator in the box" if self.proved else
                     "NOT proved for every operator in the box")
            head = (f"k_d = {self.k_d:.10g} over {rng}, forces {self.force_range[0]:g}-"
                    f"{self.force_range[1]:g}: {state}; limited by {self.binding}")
        lines = [head]
        for key, label in (("gain_margin", "gain margin"),
                           ("lower_gain_margin", "lower gain margin"),
                           ("phase_margin_deg", "phase margin (deg)"),
                           ("delay_margin_s", "delay margin (s)"),
                           ("spectral_radius", "spectral radius")):
            w = self.worst_operator.get(key)
            if not w:
                continue
            op = ", ".join(f"{k}={v:g}" for k, v in w["operator"].items())
            lines.append(f"  {label:<20} {w['value']:.6g} at force {w['force']:g}, "
                         f"operator {op} ({w['how']})")
        if self.k_d is not None and math.isfinite(self.settling_time_s):
            lines.append(f"  {'error settling (1 %)':<20} {self.settling_time_s:.6g} s, worst "
                         f"over the sampled operators (the objective: roots weighted by "
                         f"their residue in the fixture's step response)")
        lines.append(f"  {self.note}")
        return "\n".join(lines)

    def to_dict(self):
        """JSON-ready dict (infinite or undefined numbers as None)."""
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {"task": self.task, "user": self.user, "k_d": self.k_d,
                "feasible": self.feasible, "proved": self.proved,
                "certified": self.certified, "reason": self.reason,
                "binding": self.binding, "force_range": list(self.force_range),
                "forces": list(self.forces), "requirements": dict(self.requirements),
                "box": {k: [float(lo), float(hi)] for k, (lo, hi) in self.box.items()},
                "gain_margin": num(self.gain_margin),
                "lower_gain_margin": num(self.lower_gain_margin),
                "phase_margin_deg": num(self.phase_margin_deg),
                "delay_margin_s": num(self.delay_margin_s),
                "spectral_radius": num(self.spectral_radius),
                "convergence_time_s": num(self.convergence_time_s),
                "settling_time_s": num(self.settling_time_s), "objective": self.objective,
                "worst_operator": {k: dict(v, value=num(v["value"]))
                                   for k, v in self.worst_operator.items()},
                "operators_sampled": len(self.operators), "note": self.note}


#: Relative width of the certified phase/delay brackets of the design
#: (:func:`analysis.robust_rotation.worst_margins`).
_CERT_RTOL = 1e-3

#: Rounds of re-design with the operators the certified brackets find.
_CERT_ROUNDS = 3


def _rotation_brackets(task, user, fixed, box, forces, k_d, keys):
    """Certified brackets of the worst phase/delay margins over the box at
    ``k_d``, the worst over the grid forces: ``{key: {"lower", "upper",
    "operator", "force", "k_d", "cells"}}`` (``lower`` None where not
    proved; :func:`analysis.robust._certified_rotations`)."""
    from .robust import _AXES, _certified_rotations, _delay_values
    from .stability import _design

    axes = [a for a in _AXES if a in box]
    which = tuple({"phase_margin_deg": "phase", "delay_margin_s": "delay"}[k] for k in keys)
    out = {key: dict(lower=math.inf, upper=math.inf, operator={}, force=math.nan, k_d=k_d)
           for key in keys}
    cells = 0
    for F in forces:
        design = _design(task, user, dict(fixed, force=float(F)), func="recommend_kd",
                         exclude=("k_d",))
        res, why, n = _certified_rotations(task, user, design, axes, box,
                                           _delay_values(design, box), k_d, which=which)
        cells += n
        for key in keys:
            cur = out[key]
            if key not in res:   # no checked family: nothing proved at this force
                cur["lower"] = None
                continue
            lower, upper, op = res[key]
            if upper < cur["upper"] or not math.isfinite(cur["force"]):
                cur.update(upper=upper, operator=op, force=float(F))
            cur["lower"] = None if lower is None or cur["lower"] is None \
                else min(lower, cur["lower"])
    for key in keys:
        out[key]["cells"] = cells if key == keys[0] else 0
    return out


def _kd_to_g(k):
    return math.inf if k >= 1.0 else k / (1.0 - k)


def _robust_sets(task, user, fixed, box, forces):
    """The robust stable set at every grid force (StabilityWarning muted:
    a NOT-certified set says so in its own flags, carried to the result)."""
    from .robust import robust_stable_kd
    from .stability import StabilityWarning

    out = []
    for F in forces:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)
            out.append(robust_stable_kd(task, user, **dict(fixed, force=float(F)), **box))
    return out


def _end_operator(s, kd, end):
    """The operator of ``s.worst`` at piece end ``kd`` (or None)."""
    return next((w["operator"] for w in s.worst if w["end"] == end and w["k_d"] == kd), None)


def _gm_pieces(sets, forces, gm):
    """Intervals of ``g`` meeting the two-sided gain margin for every operator
    at every force, each end with ``(force, operator)`` of the set that sets it."""
    pieces = None
    for s, F in zip(sets, forces):
        here = []
        for lo, hi in s.intervals:
            a, b = gm * _kd_to_g(lo), _kd_to_g(hi) / gm
            if b > a:
                here.append((a, b, (float(F), _end_operator(s, lo, "lo")),
                             (float(F), _end_operator(s, hi, "hi"))))
        if pieces is None:
            pieces = here
        else:
            pieces = [(max(p[0], q[0]), min(p[1], q[1]),
                       p[2] if p[0] >= q[0] else q[2], p[3] if p[1] <= q[1] else q[3])
                      for p in pieces for q in here if min(p[1], q[1]) > max(p[0], q[0])]
        if not pieces:
            return []
    return sorted(pieces, key=lambda p: p[0])


@in_design_scope
def robust_recommend_kd(task, user, *, force_range=None, min_gain_margin=2.0,
                        min_phase_margin_deg=45.0, min_delay_margin_s=None,
                        n_forces=9, **params):
    """Fastest ``k_d`` meeting margin requirements for every operator in a box.

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.recommend_kd` (``user="human"``: the box is
        the operator's).
    force_range, min_gain_margin, min_phase_margin_deg, min_delay_margin_s, n_forces
        As for :func:`analysis.recommend_kd`.
    **params
        Its keywords; those of :data:`analysis.robust.BOX_KEYWORDS` may be
        ranges ``(lo, hi)`` (``arm_mass`` kg, ``arm_damping`` N s/m,
        ``arm_stiffness`` N/m, ``human_gain`` N/m or N m/rad,
        ``human_delay`` s in whole servo ticks).

    Returns
    -------
    RobustKdDesign
        Or the point :class:`analysis.design.KdDesign` when every range is
        degenerate.

    Examples
    --------
    The path with its error read every servo tick (the Edge Theorem
    applies), a mass range, gain margin 2 only:

    >>> d = robust_recommend_kd("path", "human", sensor_period=1/300,
    ...                         sensor_latency=1/300, human_delay=2/300,
    ...                         arm_mass=(0.5, 1.0), min_phase_margin_deg=None,
    ...                         n_forces=2)
    >>> d.certified, d.proved, d.worst_operator["gain_margin"]["how"]
    (True, True, 'certified')
    """
    from .robust import split_box

    kw = _design_keywords(task, user, params, "recommend_kd")
    fixed, box = split_box(kw)
    if not box:
        from .design import recommend_kd

        return recommend_kd(task, user, force_range=force_range,
                            min_gain_margin=min_gain_margin,
                            min_phase_margin_deg=min_phase_margin_deg,
                            min_delay_margin_s=min_delay_margin_s, n_forces=n_forces,
                            **{k: v for k, v in fixed.items()
                               if k in params and k not in ("k_d", "force")})
    if user != "human":
        raise ValueError(f"a range of {tuple(box)} needs user='human' (got {user!r})")
    F1, F2, req, n_forces = _requirements(fixed, force_range, min_gain_margin,
                                          min_phase_margin_deg, min_delay_margin_s,
                                          n_forces)
    fixed.pop("k_d", None)
    forces = np.unique(np.linspace(F1, F2, int(n_forces)))
    rho_forces = np.unique(np.concatenate([forces, np.linspace(F1, F2, _RHO_FORCES)]))
    ops = sampled_operators(fixed, box)
    if len(ops) * forces.size > MAX_PAIRS:
        raise ValueError(
            f"n_forces={n_forces} times the box's {len(ops)} sampled operators is "
            f"{len(ops) * forces.size} margin evaluations per candidate k_d (allowed: at "
            f"most {MAX_PAIRS}, analysis.boxdesign.MAX_PAIRS); fewer forces, or a shorter "
            f"human_delay range ({box.get('human_delay', 'none')})")
    import symbolic

    dt = symbolic.plant_arrays(task, user, kind="closed",
                               **dict(fixed, **ops[0], k_d=0.0, force=F2)).dt
    sets = _robust_sets(task, user, fixed, box, forces)
    certified = all(s.certified for s in sets)
    how_gm = "certified" if certified else "NOT certified"
    methods = sorted({s.method for s in sets})
    common = dict(task=task, user=user, force_range=(F1, F2),
                  forces=tuple(map(float, forces)), requirements=req, dt=dt,
                  box={k: tuple(v) for k, v in box.items()}, certified=certified,
                  operators=tuple(ops), stable_sets=tuple(sets))
    sampled = (f"phase and delay margins and the spectral radius: the worst over "
               f"{len(ops)} sampled operators (vertices and centre"
               + (", every delay tick" if "human_delay" in box else "")
               + "), an upper bound of the worst margin over the box, NOT proved")
    gm_note = (f"stability and gain margins for every operator in the box from the "
               f"robust k_d sets at the {forces.size} grid forces ("
               + ", ".join(methods) + ("; certified" if certified else
                                       "; NOT certified: some set is not proved (sampled "
                                       "operators or undecided sub-boxes, its note says "
                                       "which)") + ")")

    def infeasible(reason):
        return RobustKdDesign(k_d=None, feasible=False, reason=reason, binding=None,
                              spectral_radius=math.nan, worst_rho_force=math.nan,
                              convergence_time_s=math.inf, gain_margin=math.nan,
                              phase_margin_deg=math.nan, delay_margin_s=math.nan,
                              lower_gain_margin=None, proved=False,
                              note=f"{gm_note}; {sampled}", **common)

    pieces = _gm_pieces(sets, forces, req["min_gain_margin"])
    if not pieces:
        return infeasible(
            f"no k_d is stable with gain margin >= {req['min_gain_margin']:g} for every "
            f"operator in the box at every force in [{F1:g}, {F2:g}] ({how_gm})")

    def rho_box(task_, user_, kw_, forces_, g):
        return np.max([_settle_radius(task_, user_, dict(kw_, **op), forces_, g)
                       for op in ops], axis=0)

    best = None
    for lo, hi, *_ in pieces:
        hi_eff = hi if math.isfinite(hi) else (lo if lo > 0 else 1.0) * 1e6
        g, r = _minimise_rho(task, user, fixed, forces, lo, hi_eff, rho=rho_box)
        if best is None or r < best[1]:
            best = (g, r, lo, hi_eff)
    g, r, lo, hi = best
    binding = "gain margin" if abs(g - hi) <= 1e-9 * hi else "convergence"
    if binding == "gain margin" and lo > 0 and abs(g - lo) <= 1e-9 * lo:
        binding = "lower gain margin"
    pairs = [(op, float(F)) for op in ops for F in forces]

    def margins_at(pair, gv, samples=True):
        from .design import _margins_at

        op, F = pair
        return _margins_at(task, user, dict(fixed, **op), F, gv, samples)

    g0, r0, binding0 = g, r, binding
    keys = [k for k in ("phase_margin_deg", "delay_margin_s")
            if req[f"min_{k}"] is not None]
    req_s, cert, cert_cells, extra = dict(req), {}, 0, []
    for attempt in range(_CERT_ROUNDS + 1):
        out = _watched_limit(
            margins_at, pairs, g0, r0, binding0, lo, req_s,
            lambda g_lim: _minimise_rho(task, user, fixed, forces, lo, g_lim, rho=rho_box))
        if isinstance(out, set):
            return infeasible(f"{', '.join(sorted(out))} not met at any tested k_d "
                              f"below the gain-margin limit (sampled operators"
                              + (f" and {len(extra)} found by the certified brackets"
                                 if extra else "") + ")")
        g, r, binding, names, ms = out
        fails = {n for m in ms for n in _meets(m, req)}
        k_d = float(g / (1.0 + g))
        if not (keys and certified and not fails):
            break
        # the certified brackets at this k_d (analysis.robust_rotation), every force
        cert, again = _rotation_brackets(task, user, fixed, box, forces, k_d, keys), False
        cert_cells += sum(c["cells"] for c in cert.values())
        for key in keys:
            c, need = cert[key], req[f"min_{key}"]
            if c["upper"] < need * (1 - _REQ_RTOL):   # a real operator misses it
                extra.append(c["operator"])
                pairs.append((c["operator"], c["force"]))
                again = True
            elif c["lower"] is not None and c["lower"] < need and \
                    req_s[f"min_{key}"] == need:       # within the bracket: aim above it
                req_s[f"min_{key}"] = need * (1 + 2 * _CERT_RTOL)
                again = True
        if not again or attempt == _CERT_ROUNDS:
            break
    # worst cases: gain margins from the robust sets, the rest over the samples
    worst = {}
    gm_v, lgm_v = math.inf, None
    in_band = False   # k_d within a certified set's tolerance of an end: not proved
    for s, F in zip(sets, forces):
        piece = s.piece(k_d)
        if piece is None:  # cannot happen inside the gm pieces; kept sound
            fails.add("stability")
            continue
        in_band |= bool(s.certified and s.proved_piece(k_d) is None)
        plo, phi = piece
        if phi < 1.0 and _kd_to_g(phi) / g < gm_v:
            gm_v = _kd_to_g(phi) / g
            worst["gain_margin"] = dict(operator=_end_operator(s, phi, "hi"),
                                        force=float(F), value=gm_v, how=how_gm)
        if plo > 0.0:
            lv = _kd_to_g(plo) / g
            if lgm_v is None or lv > lgm_v:
                lgm_v = lv
                worst["lower_gain_margin"] = dict(operator=_end_operator(s, plo, "lo"),
                                                  force=float(F), value=lv, how=how_gm)
    proved_keys = set()
    for key in ("phase_margin_deg", "delay_margin_s"):
        vals = [(getattr(m, key), p) for m, p in zip(ms, pairs) if getattr(m, key) is not None]
        if vals:
            v, (op, F) = min(vals, key=lambda t: t[0])
            worst[key] = dict(operator={k: float(x) for k, x in op.items()},
                              force=F, value=float(v), how="sampled")
        c = cert.get(key)
        if c is not None and c["k_d"] == k_d:   # certified at this very k_d
            if key not in worst or c["upper"] <= worst[key]["value"]:
                worst[key] = dict(operator={k: float(x) for k, x in c["operator"].items()},
                                  force=c["force"], value=float(c["upper"]), how="sampled")
            if c["lower"] is not None:
                worst[key].update(how="certified", lower_bound=float(c["lower"]))
                if c["lower"] >= req[f"min_{key}"]:
                    proved_keys.add(key)
            if c["upper"] < req[f"min_{key}"] * (1 - _REQ_RTOL):
                fails.add({"phase_margin_deg": "phase margin",
                           "delay_margin_s": "delay margin"}[key])
    rho_all = np.array([_rho(task, user, dict(fixed, **op), rho_forces, np.array([g]))[0]
                        for op in ops])  # (ops, forces)
    io, jf = np.unravel_index(int(np.argmax(rho_all)), rho_all.shape)
    r = float(rho_all[io, jf])
    r_settle = float(np.max([_settle_radius(task, user, dict(fixed, **op), rho_forces,
                                            np.array([g]))[0] for op in ops]))
    worst["spectral_radius"] = dict(operator={k: float(x) for k, x in ops[io].items()},
                                    force=float(rho_forces[jf]), value=r, how="sampled")
    feasible = not fails
    sampled_req = any(k not in proved_keys for k in keys)
    proved = bool(feasible and certified and not sampled_req and not in_band)
    reason = (f"meets every requirement at the {forces.size} grid forces for "
              + ("every operator in the box (proved)" if proved else
                 "every operator in the box by the robust sets' gain margins ("
                 + how_gm + ")" + ("; phase/delay margins at the sampled operators only"
                                   if sampled_req else "")
                 + ("; k_d lies within a robust set's tolerance of its end, where "
                    "stability is not proved" if in_band else ""))
              + f"; limited by {binding}") if feasible else (
        f"re-check failed: {', '.join(sorted(fails))}")
    if keys and cert:
        sampled = (f"phase and delay margins: certified brackets at the design's k_d at "
                   f"every grid force (analysis.robust_rotation, {cert_cells} operator "
                   f"cells"
                   + (f"; {len(extra)} operator(s) found by them joined the design"
                      if extra else "")
                   + (f"; the design aims at {1 + 2 * _CERT_RTOL:g} x the requirement at "
                      f"the sampled operators so that the {_CERT_RTOL:g} bracket proves it"
                      if req_s != req else "")
                   + "): " + ", ".join(
                       f"{key} " + ("proved" if key in proved_keys else "NOT proved")
                       + (f" (>= {worst[key]['lower_bound']:.6g})"
                          if "lower_bound" in worst.get(key, {}) else "")
                       for key in keys)
                   + f"; the spectral radius: the worst over {len(ops)} sampled operators")
    binding_op = worst.get({"gain margin": "gain_margin",
                            "lower gain margin": "lower_gain_margin",
                            "phase margin": "phase_margin_deg",
                            "delay margin": "delay_margin_s",
                            "convergence": "spectral_radius"}.get(binding, ""))
    note = f"{gm_note}; {sampled}"
    if binding_op:
        note += (f"; the binding {binding} is set by "
                 + ", ".join(f"{k}={v:g}" for k, v in (binding_op["operator"] or {}).items())
                 + f" at force {binding_op['force']:g} ({binding_op['how']})")
    pm = worst.get("phase_margin_deg", {}).get("value", math.nan)
    dm = worst.get("delay_margin_s", {}).get("value", math.nan)
    worst_force = {k: v["force"] for k, v in worst.items()}
    at_max = all(worst_force.get(k, float(forces[-1])) == float(forces[-1])
                 for k in ("gain_margin", "phase_margin_deg", "delay_margin_s"))
    return RobustKdDesign(
        k_d=k_d, feasible=feasible, reason=reason, binding=binding,
        spectral_radius=r, worst_rho_force=float(rho_forces[jf]),
        convergence_time_s=_t99(r, dt), gain_margin=gm_v, phase_margin_deg=pm,
        delay_margin_s=dm, lower_gain_margin=lgm_v, worst_force=worst_force,
        margins=tuple(ms), worst_case_at_max_force=bool(at_max), proved=proved,
        worst_operator=worst, note=note, settling_time_s=_t99(r_settle, dt),
        objective=OBJECTIVE, **common)
