r"""The result, the measure and the run of an operator validation campaign.

:class:`OperatorValidation`, :func:`late_early_ratio` and the canonical-path run, shared by the
box (:mod:`analysis.operator_box`) and passive (:mod:`analysis.operator_passive`)
campaigns of :mod:`analysis.operator_validation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


_T = 1 / 300


def late_early_ratio(errors):
    """``max |e|`` over the last fifth over ``max |e|`` over the first fifth.

    Parameters
    ----------
    errors : ndarray, shape (n_records, B)

    Returns
    -------
    ndarray, shape (B,)
        ``inf`` where the run is not finite.
    """
    e = np.abs(np.asarray(errors, dtype=float))
    n = e.shape[0]
    q = max(1, n // 5)
    early = np.nanmax(e[:q], axis=0)
    late = np.nanmax(e[-q:], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = late / early
    return np.where(np.isfinite(r), r, np.inf)


@dataclass(frozen=True)
class OperatorValidation:
    """One campaign's numbers (see the module docstring).

    Attributes
    ----------
    kind : {"box", "passive"}
    design : dict
        The model keywords (``k_d`` aside).
    certificate : dict
        What certifies the design: the robust set (intervals, method,
        certified, worst) or the passivity result (passive, kd_max,
        criterion).
    k_d_inside, k_d_outside : float
    operators : dict
        Counts per class run inside.
    ticks : int
        Servo ticks of each run.
    ratio_inside : dict
        Per operator class inside, the largest ``late_early`` ratio and the
        largest ``late_initial`` (``max |e|`` over the last fifth over
        ``|e0|``).
    ratio_outside : dict
        The same two figures of the worst operator outside.
    worst_operator : dict
        The operator run outside.
    linear : dict
        Linear figures (spectral radii) beside the runs.
    stable_inside, unstable_outside : bool
        Every run inside decays (``late_initial`` below ``decay``); the
        worst operator outside does not (``late_initial`` above 1: a growth
        the law's saturation may turn into a limit cycle, so ``late_early``
        can be near 1 there).
    decay : float
        The ratio threshold of "decays".
    seconds : float
        Wall time of the campaign.
    notes : list of str
    """

    kind: str
    design: dict
    certificate: dict
    k_d_inside: float
    k_d_outside: float
    operators: dict
    ticks: int
    ratio_inside: dict
    ratio_outside: float
    worst_operator: dict
    linear: dict
    stable_inside: bool
    unstable_outside: bool
    decay: float
    seconds: float
    notes: list = field(default_factory=list)

    def to_dict(self):
        """JSON-ready dict (inf as the string "inf")."""
        def clean(x):
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            if isinstance(x, (np.floating, float)):
                x = float(x)
                return x if math.isfinite(x) else str(x)
            if isinstance(x, np.integer):
                return int(x)
            if isinstance(x, np.bool_):
                return bool(x)
            return x
        return clean({k: getattr(self, k) for k in (
            "kind", "design", "certificate", "k_d_inside", "k_d_outside", "operators",
            "ticks", "ratio_inside", "ratio_outside", "worst_operator", "linear",
            "stable_inside", "unstable_outside", "decay", "seconds", "notes")})

    def describe(self):
        """Text summary."""
        lines = [f"{self.kind} campaign: k_d {self.k_d_inside:.6g} inside, "
                 f"{self.k_d_outside:.6g} outside; {sum(self.operators.values())} "
                 f"operators x {self.ticks} ticks"]
        for k, v in self.ratio_inside.items():
            lines.append(f"  inside  {k:<14} n = {self.operators.get(k, 0):4d}  "
                         f"largest late/early {v['late_early']:.3g}, late/initial "
                         f"{v['late_initial']:.3g}")
        lines.append(f"  outside worst operator {self.worst_operator}: late/early "
                     f"{self.ratio_outside['late_early']:.3g}, late/initial "
                     f"{self.ratio_outside['late_initial']:.3g}")
        lines.append("  linear: " + ", ".join(f"{k} {v:.6g}" if isinstance(v, float)
                                              else f"{k} {v}"
                                              for k, v in self.linear.items()))
        verdict = ("every operator inside decays" if self.stable_inside else
                   "NOT every operator inside decays")
        verdict += ("; the worst outside grows" if self.unstable_outside else
                    "; the worst outside does NOT grow")
        lines.append("  " + verdict)
        lines += ["  note: " + n for n in self.notes]
        return "\n".join(lines)


_AXES = ("arm_mass", "arm_damping", "arm_stiffness")


def _canonical_run(design, k_d, operator, e0, duration, stride):
    from models.simulate import simulate
    from models.users import HumanModel

    kw = {k: v for k, v in design.items() if k not in _AXES}
    r = simulate("path", "human", canonical=True, human=HumanModel.canonical(),
                 operator=operator, k_d=k_d, initial_error=e0, duration=duration,
                 record_stride=stride, divergence_bound=1.0, progress=False, **kw)
    e = np.asarray(r.errors).reshape(r.errors.shape[0], -1)
    div = np.asarray(r.diverged).reshape(-1)
    ratio = np.where(div, np.inf, late_early_ratio(e))
    q = max(1, e.shape[0] // 5)
    growth = np.where(div, np.inf, np.nanmax(np.abs(e[-q:]), axis=0) / abs(e0))
    return ratio, growth, int(r.options["n_ticks"])
