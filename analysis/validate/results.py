"""Result objects of the validation: one case, an excluded case, the grid.

:class:`CaseValidation`, :class:`ExcludedCase` and :class:`ValidationResult`
(with its JSON summary), and the agreement target
:data:`VALIDATION_TARGET`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .cases import ValidationCase
from .floquet_reference import FLOQUET_CRITERION

__all__ = ["VALIDATION_TARGET", "CaseValidation", "ExcludedCase", "ValidationResult"]


#: The issue's agreement target: relative disagreement in ``k_d`` <= 2 %.
VALIDATION_TARGET = 0.02


@dataclass(frozen=True)
class CaseValidation:
    """Linear and simulated boundary of one case.

    Attributes
    ----------
    case : ValidationCase
    linear_boundary : float
        Exact linear ``k_d`` boundary (upper end of the piece containing 0+).
    simulated_boundary : float
        The simulator's boundary (nan if no transition was found).
    bracket : (float, float)
        Simulated ``k_d`` bracket of the final round (stable, unstable).
    rel_disagreement : float
        ``|k_sim - k_lin| / k_lin`` (inf if no transition was found).
    rel_disagreement_g : float
        The same for the loop-gain factor ``g = k_d / (1 - k_d)``.
    estimate : str
        ``"interpolated"`` (zero of the growth rate), ``"midpoint"``
        (bracket midpoint) or ``"failed"``.
    horizon_s, settle_s : float
        Simulated time and its settling part (s).
    dt : float
        Sample time of the error record and the linear model (s).
    window : int
        RMS window (samples).
    initial_error : float
        ``e0`` (m or rad).
    sigma : float
        ``d ln rho / d ln g`` at the linear boundary (per sample).
    rho2 : float
        Largest modulus of the other closed-loop roots at the boundary.
    crossing_angle : float
        Angle of the crossing root ``z = e^{j theta}`` (rad).
    resolution_g : float
        Relative loop-gain offset resolved by the horizon,
        ``kappa / (sigma n_meas)``.
    rate_sim, rate_lin : (float, float)
        Growth rates (1/s) at the two bracket ends: simulated (the criterion's
        slope) and linear (``ln rho / dt``), an independent check.
    n_pieces : int
        Stable pieces of the linear set.
    rotation_angle : float
        Cone: ``Delta = c F T (d + L N + N/2)`` (rad), the turn of the error
        frame between error sample and applied correction; 0 for the path.
    linear_boundary_rotated : float
        The linear boundary with the loop gains ``a``, ``h`` scaled by
        ``cos(rotation_angle)`` (nan if that set has no boundary below 1).
    rel_disagreement_rotated : float
        ``|k_sim - k_rot| / k_rot``.
    note : str
    resolved : bool
        Full simulator, sine path: True when the Floquet exponents at the
        bracket ends agree in sign with the simulator there
        (:data:`FLOQUET_CRITERION`).  Full simulator, cone: False when the
        growth rates at both bracket ends are below 1 % of the linear
        model's there (a flat envelope, see ``_UNRESOLVED``).
    floquet_boundary : float
        Sine path, full simulator: the Floquet boundary (upper end of the
        first stable piece of :mod:`analysis.floquet`; nan otherwise).
    rel_disagreement_floquet : float
        ``|k_sim - k_floquet| / k_floquet``.
    rate_floquet : (float, float)
        Largest Floquet exponents (1/s) at the bracket ends.
    no_transition : str
        When the search found no transition: ``"stable"`` (stable at every
        gain of the widest bracket) or ``"unstable"`` (unstable at its
        lowest gain); ``""`` otherwise.
    """

    case: ValidationCase
    linear_boundary: float
    simulated_boundary: float
    bracket: tuple
    rel_disagreement: float
    rel_disagreement_g: float
    estimate: str
    horizon_s: float
    settle_s: float
    dt: float
    window: int
    initial_error: float
    sigma: float
    rho2: float
    crossing_angle: float
    resolution_g: float
    rate_sim: tuple
    rate_lin: tuple
    n_pieces: int = 1
    rotation_angle: float = 0.0
    linear_boundary_rotated: float = math.nan
    rel_disagreement_rotated: float = math.nan
    note: str = ""
    resolved: bool = True
    no_transition: str = ""
    floquet_boundary: float = math.nan
    rel_disagreement_floquet: float = math.nan
    rate_floquet: tuple = (math.nan, math.nan)


@dataclass(frozen=True)
class ExcludedCase:
    """A case left out of the comparison, and why."""

    case: ValidationCase
    reason: str
    intervals: tuple = ()


@dataclass(frozen=True)
class ValidationResult:
    """Simulated against linear ``k_d`` boundaries over a grid of cases.

    Attributes
    ----------
    cases : tuple of CaseValidation
    excluded : tuple of ExcludedCase
    max_rel_disagreement : float
        Largest ``|k_sim - k_lin| / k_lin`` over the validated cases (the
        issue's measure; target <= :data:`VALIDATION_TARGET`).
    max_rel_disagreement_g : float
        Largest relative disagreement of the loop-gain factor ``g``.
    max_rel_disagreement_rotated : float
        Largest ``k_d`` disagreement with the rotation-scaled linear
        boundary (the diagnosis of the cone's rotating error frame; over
        the cases where it was computed).
    linear_model_rotates : bool
        :func:`linear_model_rotates`: the validated linear model includes
        the cone's rotating error frame (then the diagnosis is skipped).
    model : str
        ``"canonical"`` or ``"full"`` (the simulator validated, see
        :func:`validate_boundaries`).
    max_horizon_s : float
        Longest simulated time of a case (s).
    method : str
        Search method (see the module docstring).
    criterion : str
        Growth criterion, one line.
    settings : dict
        ``resolution``, ``kappa``, ``points``, ``gamma``, ``floor``,
        ``ceiling``, ``settle_decay``, ``e0_gse``.
    n_simulate_calls : int
        Batched simulate calls.
    n_member_ticks : int
        Simulated robot ticks summed over all members.
    elapsed_s : float
        Wall-clock time of the validation (s).
    """

    cases: tuple
    excluded: tuple
    max_rel_disagreement: float
    max_rel_disagreement_g: float
    max_rel_disagreement_rotated: float
    max_horizon_s: float
    method: str
    criterion: str
    linear_model_rotates: bool = False
    model: str = "canonical"
    settings: dict = field(default_factory=dict)
    n_simulate_calls: int = 0
    n_member_ticks: int = 0
    elapsed_s: float = math.nan

    @property
    def worst(self):
        """The validated case with the largest ``k_d`` disagreement."""
        return max(self.cases, key=lambda c: c.rel_disagreement) if self.cases else None

    def summary(self):
        """JSON-friendly summary (floats, strings, lists)."""
        w = self.worst
        by = {}
        for c in self.cases:
            key = f"{c.case.task}/{c.case.user}"
            d = by.setdefault(key, {"n_cases": 0, "max_rel_disagreement": 0.0,
                                    "max_rel_disagreement_g": 0.0,
                                    "max_rel_disagreement_rotated": 0.0,
                                    "kd_linear_range": [math.inf, -math.inf]})
            d["n_cases"] += 1
            d["max_rel_disagreement"] = max(d["max_rel_disagreement"], c.rel_disagreement)
            d["max_rel_disagreement_g"] = max(d["max_rel_disagreement_g"],
                                              c.rel_disagreement_g)
            if not math.isnan(c.rel_disagreement_rotated):
                d["max_rel_disagreement_rotated"] = max(d["max_rel_disagreement_rotated"],
                                                        c.rel_disagreement_rotated)
            d["kd_linear_range"] = [min(d["kd_linear_range"][0], c.linear_boundary),
                                    max(d["kd_linear_range"][1], c.linear_boundary)]
        lin = [c for c in self.cases if math.isfinite(c.simulated_boundary)
               and c.resolved]
        return {
            "model": self.model,
            "n_unresolved": sum(not c.resolved for c in self.cases),
            "n_floquet": sum(math.isfinite(c.rate_floquet[0]) for c in self.cases),
            "n_resolved_by_floquet": sum(c.resolved and math.isfinite(c.rate_floquet[0])
                                         for c in self.cases),
            "max_rel_disagreement_floquet": max(
                (c.rel_disagreement_floquet for c in self.cases
                 if math.isfinite(c.rel_disagreement_floquet)), default=math.nan),
            "n_floquet_within_1pct": sum(c.rel_disagreement_floquet <= 0.01
                                         for c in self.cases
                                         if math.isfinite(c.rel_disagreement_floquet)),
            "floquet_criterion": FLOQUET_CRITERION,
            "max_rel_disagreement_resolved": max(
                (c.rel_disagreement for c in lin), default=math.nan),
            # one-sided: the simulator unstable below the linear boundary
            # (the linear bound not conservative), and the cases whose
            # search found the simulator stable (or unstable) over the
            # whole bracket
            "max_nonconservative": max(
                (max(0.0, (c.linear_boundary - c.simulated_boundary) / c.linear_boundary)
                 for c in lin), default=math.nan),
            "n_simulated_above_linear": sum(c.simulated_boundary > c.linear_boundary
                                            for c in lin),
            "n_stable_over_bracket": sum(c.no_transition == "stable"
                                         for c in self.cases),
            "n_unstable_over_bracket": sum(c.no_transition == "unstable"
                                           for c in self.cases),
            "max_rel_disagreement": self.max_rel_disagreement,
            "max_rel_disagreement_g": self.max_rel_disagreement_g,
            "max_rel_disagreement_rotated": self.max_rel_disagreement_rotated,
            "linear_model_rotates": self.linear_model_rotates,
            "max_rotation_angle_rad": max((c.rotation_angle for c in self.cases),
                                          default=0.0),
            "target": VALIDATION_TARGET,
            "within_target": bool(self.max_rel_disagreement <= VALIDATION_TARGET),
            "n_cases": len(self.cases),
            "n_excluded": len(self.excluded),
            "n_interpolated": sum(c.estimate == "interpolated" for c in self.cases),
            "over_target": [{"task": c.case.task, "user": c.case.user,
                             "label": c.case.label, "rel_disagreement": c.rel_disagreement,
                             "rotation_angle_rad": c.rotation_angle,
                             "rel_disagreement_rotated": c.rel_disagreement_rotated}
                            for c in self.cases if c.rel_disagreement > VALIDATION_TARGET],
            "excluded": [{"task": x.case.task, "user": x.case.user,
                          "label": x.case.label, "reason": x.reason}
                         for x in self.excluded],
            "worst_case": None if w is None else {
                "task": w.case.task, "user": w.case.user, "label": w.case.label,
                "kd_linear": w.linear_boundary, "kd_simulated": w.simulated_boundary},
            "by_task_user": by,
            "max_horizon_s": self.max_horizon_s,
            "n_simulate_calls": self.n_simulate_calls,
            "n_member_ticks": self.n_member_ticks,
            "elapsed_s": self.elapsed_s,
            "method": self.method,
            "criterion": self.criterion,
            "settings": dict(self.settings),
        }
