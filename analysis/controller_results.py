r"""The results of :func:`analysis.controller_design.recommend_controller`.

:class:`ControllerDesign` (a scan of a controller setting) and
:class:`FixedKdDesign` (a given ``k_d`` at one setting); the feasibility and
the transparency cost they report are described in
:mod:`analysis.controller_design` (the "module docstring" below).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .stability.results import format_end


@dataclass(frozen=True)
class ControllerDesign:
    """Result of :func:`recommend_controller`.

    Attributes
    ----------
    task, user : str
    variable : str
        ``"force_filter_hz"`` (Hz), ``"virtual_mass"`` (kg; kg m^2 cone) or
        ``"velocity_bandwidth_hz"`` (Hz).
    values : tuple of float
        Grid of the variable.
    feasible : tuple of bool
        Whether the gain-margin requirement can be met at each value.
    kd_pieces : tuple of tuple
        At each value, the ``k_d`` intervals meeting the gain margin at
        every grid force.
    boundaries : tuple of float
        Located feasibility boundaries of the variable (rel. ``_VAR_RTOL``).
    operator_frequency_hz : float
        Frequency of the transparency cost (Hz); with a band, its lower end.
    admittance_ratio : tuple of float
        ``|Y(f_op)| / |Y_0(f_op)|`` along ``D`` at each value (over a band:
        its smallest value on the band's grid).
    force_factor : tuple of float
        ``1 / admittance_ratio``: force needed for the same velocity.
    inertial_force : tuple of float or None
        ``m_v a`` at ``acceleration`` (virtual mass only).
    acceleration : float or None
    recommended : float or None
        The setting of least transparency cost among the candidates (the
        feasible grid values and the feasible ends of the located
        boundaries, refined by bisection) whose full design meets every
        requirement; without a full design the cheapest gain-margin
        feasible candidate; None when none is.
    design : analysis.design.KdDesign or None
        :func:`analysis.design.recommend_kd` at ``recommended``
        (:class:`analysis.boxdesign.RobustKdDesign` over a box; None when
        not run or nothing is feasible).
    requirements : dict
    certified : bool
        True when every stable ``k_d`` set behind ``feasible`` is certified
        (:attr:`analysis.StableSet.certified`); False otherwise (e.g. an
        operator box sampled by :mod:`analysis.robust`): the feasibility
        is then NOT a guarantee, and the table and note say so.
    note : str
        What the result rests on (read it: the feasibility of the table is
        the gain-margin requirement only).
    operator_band_hz : (float, float) or None
        The band of the cost, or None (one frequency).
    cost_frequency_hz : tuple of float
        Frequency (Hz) of the worst ratio at each value.
    cost_direction : str
        ``"preferred"`` (along ``D``) or ``"normal, k_d = 0"`` (cone with
        the velocity loop; module docstring).
    box : dict
        The operator box ``{name: (lo, hi)}`` (empty: one operator).
    proved : bool
        A design was found and every requirement of it is proved for every
        operator in the box (stability and gain margins from certified
        sets; phase and delay margins over a box from the certified
        brackets of :mod:`analysis.robust_rotation` at the design's
        ``k_d``: a requirement is proved when the bracket's proved lower
        end meets it).
    proof : dict
        Per item (``"feasibility (stability, gain margin)"``,
        ``"stable_kd"``, ``"gain_margin"``, ``"phase_margin_deg"``, ...):
        ``"certified"``, ``"NOT certified"``, ``"sampled"`` or how it was
        computed.
    stable_kd : tuple of (float, float)
        At :attr:`recommended`, the ``k_d`` intervals stable at every grid
        force (for every operator in the box).
    design_kd_pieces : tuple of (float, float)
        At :attr:`recommended`, the ``k_d`` intervals meeting the gain margin.
    recommended_cost : float or None
        Force factor ``|Y_0|/|Y|`` at :attr:`recommended`.
    candidates : tuple of dict
        The full designs tried, in order: ``value``, ``feasible``, ``k_d``,
        ``binding``, ``reason``, ``force_factor``.
    scan : tuple of dict
        Every evaluated setting (grid, bisection and refinement values) in
        increasing order: ``value``, ``feasible``, ``kd_pieces``,
        ``stable_kd``, ``admittance_ratio``, ``force_factor``: the
        trade-off curve (:func:`analysis.tradeoff.plot_controller_tradeoff`).
    """

    task: str
    user: str
    variable: str
    values: tuple
    feasible: tuple
    kd_pieces: tuple
    boundaries: tuple
    operator_frequency_hz: float
    admittance_ratio: tuple
    force_factor: tuple
    inertial_force: tuple | None
    acceleration: float | None
    recommended: float | None
    design: object = field(default=None, repr=False)
    requirements: dict = field(default_factory=dict)
    note: str = ""
    certified: bool = True
    operator_band_hz: tuple | None = None
    cost_frequency_hz: tuple = ()
    cost_direction: str = "preferred"
    box: dict = field(default_factory=dict)
    proved: bool = False
    proof: dict = field(default_factory=dict)
    stable_kd: tuple = ()
    design_kd_pieces: tuple = ()
    recommended_cost: float | None = None
    candidates: tuple = ()
    scan: tuple = field(default=(), repr=False)

    def to_dict(self):
        """JSON-ready dict: the table's columns, the requirements, the
        recommended value, its design (``k_d``, margins; over a box the whole
        :meth:`analysis.boxdesign.RobustKdDesign.to_dict`), the proof labels
        and the trade-off scan."""
        d = self.design
        design = None
        if d is not None and hasattr(d, "box") and hasattr(d, "to_dict"):
            design = d.to_dict()
        elif d is not None:
            design = {k: getattr(d, k) for k in (
                "k_d", "feasible", "binding", "reason", "spectral_radius",
                "convergence_time_s", "settling_time_s", "objective", "gain_margin",
                "lower_gain_margin", "phase_margin_deg", "delay_margin_s") if hasattr(d, k)}
        return dict(
            task=self.task, user=self.user, variable=self.variable,
            unit=_unit(self.variable, self.task), values=list(self.values),
            feasible=list(self.feasible),
            kd_pieces=[[list(p) for p in pcs] for pcs in self.kd_pieces],
            boundaries=list(self.boundaries),
            operator_frequency_hz=self.operator_frequency_hz,
            operator_band_hz=None if self.operator_band_hz is None else list(
                self.operator_band_hz),
            cost_frequency_hz=list(self.cost_frequency_hz),
            cost_direction=self.cost_direction,
            admittance_ratio=list(self.admittance_ratio),
            force_factor=list(self.force_factor),
            inertial_force=None if self.inertial_force is None else list(
                self.inertial_force),
            acceleration=self.acceleration, recommended=self.recommended,
            recommended_cost=self.recommended_cost,
            design=design, requirements=dict(self.requirements),
            box={k: list(v) for k, v in self.box.items()},
            certified=self.certified, proved=self.proved, proof=dict(self.proof),
            stable_kd=[list(p) for p in self.stable_kd],
            design_kd_pieces=[list(p) for p in self.design_kd_pieces],
            candidates=[dict(c) for c in self.candidates],
            scan=[dict(r) for r in self.scan], verdict=self.verdict(), note=self.note)

    def verdict(self):
        """``"PROVED"``, ``"NOT proved"`` or ``"NO DESIGN"`` (first word of
        :meth:`describe`)."""
        if self.recommended is None or (self.candidates and self.design is None):
            return "NO DESIGN"
        return "PROVED" if self.proved else "NOT proved"

    def describe(self):
        """Multi-line printout: the verdict and recommended setting, its
        ``k_d`` sets and design with each margin's label, then the table."""
        unit = _unit(self.variable, self.task)
        word = self.verdict()
        rng = (" over the operator box " + ", ".join(
            f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in self.box.items())) if self.box else ""
        if word == "NO DESIGN":
            tried = "; ".join(f"{t['value']:.6g}: {t['reason']}" for t in self.candidates)
            lines = [f"NO DESIGN: no {self.variable} in [{self.values[0]:g}, "
                     f"{self.values[-1]:g}] {unit} meets the requirements{rng}"
                     + (f" (tried {tried})" if tried else "")]
        else:
            lines = [f"{word}: {self.variable} = {self.recommended:.6g} {unit}{rng} "
                     f"(force x{self.recommended_cost:.4f} for the same velocity)"]

            def pcs(p):  # the pieces' ends inward (format_end)
                return ", ".join(f"({format_end(a, '.6g', 'lo')}, {format_end(b, '.6g', 'hi')})"
                                 for a, b in p) or "none"
            lines.append(f"  stable k_d at every grid force: {pcs(self.stable_kd)} "
                         f"({self.proof.get('stable_kd', '-')})")
            lines.append(f"  k_d meeting gain margin {self.requirements['min_gain_margin']:g}: "
                         f"{pcs(self.design_kd_pieces)}")
            d = self.design
            if d is not None and getattr(d, "k_d", None) is not None:
                lines.append(f"  design: k_d = {d.k_d:.10g}, limited by {d.binding}")
                for key, label, u in (("gain_margin", "gain margin", ""),
                                      ("phase_margin_deg", "phase margin", " deg"),
                                      ("delay_margin_s", "delay margin", " s"),
                                      ("spectral_radius", "spectral radius", "")):
                    v = getattr(d, key, None)
                    w = (getattr(d, "worst_operator", None) or {}).get(key)
                    at = ""
                    if w and w.get("operator"):
                        at = " at " + ", ".join(f"{k}={x:g}" for k, x in
                                                w["operator"].items()) + \
                            f", force {w['force']:g}"
                    lab = self.proof.get(key, "sampled" if key == "spectral_radius"
                                         else "-")
                    # a margin down, the spectral radius (a stability claim) up
                    vs = "-" if v is None else format_end(
                        float(v), ".6g", "lo" if key == "spectral_radius" else "hi")
                    lines.append(f"    {label:<16} {vs}{u}{at} ({lab})")
        lines.append(self.table())
        lines.append(f"  {self.note}")
        return "\n".join(lines)

    def table(self):
        """The trade-off as text, one row per grid value."""
        unit = _unit(self.variable, self.task)
        at = (f"{self.operator_band_hz[0]:g}-{self.operator_band_hz[1]:g} Hz (worst)"
              if self.operator_band_hz else f"{self.operator_frequency_hz:g} Hz")
        head = (f"{self.variable} ({unit}) | feasible | k_d meeting GM | "
                f"|Y|/|Y0| at {at} | force x")
        if self.inertial_force is not None:
            head += f" | m_v a at a = {self.acceleration:g}"
        rows = [head] if self.certified else [
            "NOT proved: some stable k_d set is sampled, not certified "
            "(see .note)", head]
        for i, v in enumerate(self.values):
            pcs = ", ".join(f"({format_end(lo, '.4g', 'lo')}, {format_end(hi, '.4g', 'hi')})"
                            for lo, hi in self.kd_pieces[i]) or "none"
            r = (f"{v:.4g} | {'yes' if self.feasible[i] else 'no'} | {pcs} | "
                 f"{self.admittance_ratio[i]:.4f} | {self.force_factor[i]:.4f}")
            if self.inertial_force is not None:
                r += f" | {self.inertial_force[i]:.4g}"
            rows.append(r)
        return "\n".join(rows)


@dataclass(frozen=True)
class FixedKdDesign:
    """The margins of a given ``k_d`` at a controller setting, against the
    requirements (:func:`recommend_controller` with ``k_d``).

    Attributes mirror :class:`analysis.design.KdDesign` (``k_d``,
    ``feasible``, ``binding``, ``reason``, worst ``gain_margin``,
    ``lower_gain_margin``, ``phase_margin_deg``, ``delay_margin_s``,
    ``spectral_radius`` over the grid forces and, over a box, every
    operator) and :class:`analysis.boxdesign.RobustKdDesign`
    (``worst_operator`` with ``how``, ``certified``, ``proved``); ``margins``
    holds the :func:`analysis.margins` result of each grid force.
    """

    k_d: float
    feasible: bool
    binding: str
    reason: str
    gain_margin: float
    lower_gain_margin: float | None
    phase_margin_deg: float
    delay_margin_s: float
    spectral_radius: float
    certified: bool
    proved: bool
    forces: tuple
    worst_operator: dict = field(default_factory=dict)
    margins: tuple = field(default=(), repr=False)
    box: dict = field(default_factory=dict)

    def to_dict(self):
        """JSON-ready dict (infinite numbers as None)."""
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return dict(k_d=self.k_d, feasible=self.feasible, binding=self.binding,
                    reason=self.reason, gain_margin=num(self.gain_margin),
                    lower_gain_margin=num(self.lower_gain_margin),
                    phase_margin_deg=num(self.phase_margin_deg),
                    delay_margin_s=num(self.delay_margin_s),
                    spectral_radius=num(self.spectral_radius), certified=self.certified,
                    proved=self.proved, forces=list(self.forces),
                    box={k: list(v) for k, v in self.box.items()},
                    worst_operator={k: dict(v, value=num(v["value"]))
                                    for k, v in self.worst_operator.items()})


def _unit(variable, task):
    if variable in ("force_filter_hz", "velocity_bandwidth_hz"):
        return "Hz"
    return "kg m^2" if task == "rcm" else "kg"
