"""A design's margins against its requirements: the gate's verdict.

:func:`check_design` (the margins of :func:`analysis.margins.margins`; an
unstable or not certified design fails, a margin not computed or not proved
fails its requirement, and so does a curve's frozen-model result unless the
requirements accept it: ``accept_frozen_model``), :func:`check_designs`, :func:`assert_margins`, and
the search of a design with a controller range (:data:`GATE_VALUES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..margins import margins
from .designs import _DESIGN_RANGE_KEYS, Design, DesignFile, Requirements, make_design
from .report import format_report

__all__ = ["MarginCheck", "check_design", "GATE_VALUES", "check_designs", "assert_margins"]


# ------------------------------------------------------------------ checking
@dataclass(frozen=True)
class MarginCheck:
    """Margins of one design against its requirements.

    Attributes
    ----------
    name : str
    stable : bool
        Closed loop asymptotically stable (spectral radius < 1).
    gain_margin : float
        Factor on the fixture loop gain to instability above (1; inf if
        none).
    lower_gain_margin : float or None
        Factor below 1 at which the loop goes unstable when the gain is
        reduced, or None where reducing the gain keeps it stable.
    phase_margin_deg : float
        Phase margin (deg; inf without a gain crossover).
    delay_margin_s : float
        Extra loop delay tolerated (s; inf without a gain crossover).
    requirements : Requirements
    failures : tuple of str
        Why it failed (empty when it passed); an unstable design's first
        failure gives its spectral radius and ``k_d``.
    spectral_radius : float
        Of the closed loop, per model step (>= 1: unstable).
    designed : dict or None
        For a design with a controller range: the setting found
        (``variable``, ``value``, ``k_d``, ``verdict``, ``proof``), or
        None.
    notes : tuple of str
        What the figures do not cover (printed with the report): a curve
        whose linearisation varies along its reference (the frozen model's
        figures, NOT proved for the moving reference), a coupled fixture's
        margins (not for independent simultaneous perturbations).
    """

    name: str
    stable: bool
    gain_margin: float
    lower_gain_margin: float | None
    phase_margin_deg: float
    delay_margin_s: float
    requirements: Requirements
    failures: tuple
    spectral_radius: float = math.nan
    designed: dict | None = None
    notes: tuple = ()

    @property
    def passed(self):
        """True when there is no failure."""
        return not self.failures

    @property
    def verdict(self):
        return "PASS" if self.passed else "FAIL"


def _as_float(value):
    if value is None:
        return math.nan
    return float(value)


def check_design(design, requirements=None):
    """Compute a design's margins and compare them with its requirements.

    Parameters
    ----------
    design : Design or Mapping
        A :class:`Design`, or keywords for :func:`make_design`.
    requirements : Requirements, optional
        Replaces ``design.requirements`` entries that are not ``None``.

    Returns
    -------
    MarginCheck
    """
    if not isinstance(design, Design):
        design = make_design(design)
    reqs = design.requirements
    if requirements is not None:
        reqs = reqs.updated(requirements)
    params = dict(design.params)
    task, user = params.pop("task"), params.pop("user")
    if any(isinstance(params.get(k), tuple) for k in _DESIGN_RANGE_KEYS):
        return _frozen_failure(_check_controller_design(design.name, task, user, params,
                                                        reqs), task, reqs)
    # the verdict uses vfstab's checked figures only: python-control's
    # cross-check (6 of the 9 s of designs/paper.toml) is not run here
    m = margins(task, user, python_control=False, **params)
    stable = bool(m.stable)
    gm = _as_float(m.gain_margin)
    gm_low = m.lower_gain_margin
    gm_low = None if gm_low is None or not math.isfinite(float(gm_low)) or float(gm_low) <= 0 \
        else float(gm_low)
    pm = _as_float(m.phase_margin_deg)
    dm = _as_float(m.delay_margin_s)
    failures = []
    if not stable and getattr(m, "stable_set", None) is not None:
        failures.append(f"not stable for every operator in the box: k_d = {m.k_d:g} is "
                        f"outside the robust set {m.stable_set.describe()} (largest "
                        f"spectral radius over {m.sampled} sampled operators "
                        f"{m.spectral_radius:.4g})")
    elif not stable:
        failures.append(f"unstable: spectral radius {m.spectral_radius:.4g} "
                        f"at k_d = {m.k_d:g}")
    elif not m.verified:
        # stable by eigenvalues only: no exact stable k_d piece contains k_d
        failures.append("stability not certified (no exact stable k_d piece "
                        "contains k_d)")
    elif getattr(m, "proved", None) is False:  # a point design (Margins.proved)
        failures.append(f"stability not proved (k_d = {m.k_d:g} within the exact set's "
                        f"tolerance {m.checks['within_end_tolerance']:g} of an end of "
                        f"its piece)")
    checks = (
        ("gain margin", gm, reqs.min_gain_margin, "{:.3g}"),
        ("phase margin", pm, reqs.min_phase_margin_deg, "{:.3g} deg"),
        ("delay margin", dm, reqs.min_delay_margin_s, "{:.3g} s"),
    )
    box = getattr(m, "stable_set", None) is not None  # an operator box
    for label, value, need, fmt in checks:
        if need is None or not stable:
            continue
        bounds = getattr(m, label.split()[0] + "_margin_bounds", None) if box else None
        if box and label != "gain margin" and not (value < need) and \
                not (bounds is not None and bounds[0] >= need):
            # over a box the value is the smallest found (a real operator's:
            # an upper bound of the worst case); a pass needs the certified
            # lower bound (analysis.robust_rotation)
            how = ("certified worst in [" + fmt.format(bounds[0]) + ", "
                   + fmt.format(bounds[1]) + "]") if bounds is not None else \
                f"smallest over {m.sampled} sampled operators {fmt.format(value)}"
            failures.append(f"{label} over the operator box not proved ({how}, "
                            f"required >= {fmt.format(need)})")
            continue
        if label == "phase margin" and \
                (getattr(m, "checks", None) or {}).get("common_phase_margin_certified") is False:
            # a coupled loop's common-rotation margin that is not certified
            # may have missed a crossing below it (analysis.mimo_common)
            failures.append(f"phase margin not proved: the common rotation's margin is NOT "
                            f"certified ({fmt.format(value)}, required >= "
                            f"{fmt.format(need)})")
            continue
        if math.isnan(value):
            failures.append(f"{label} unverified (required >= {fmt.format(need)})")
        elif value < need:
            failures.append(f"{label} {fmt.format(value)} < {fmt.format(need)}")
    if stable and reqs.min_gain_margin is not None and gm_low is not None:
        factor = 1.0 / gm_low
        if factor < reqs.min_gain_margin:
            failures.append(
                f"lower gain margin 1/{factor:.3g} (unstable at {gm_low:.3g} x gain) "
                f"< {reqs.min_gain_margin:.3g}"
            )
    return _frozen_failure(
        MarginCheck(design.name, stable, gm, gm_low, pm, dm, reqs, tuple(failures),
                    float(m.spectral_radius), notes=_notes(task, m)), task, reqs)


def _frozen_failure(check, task, reqs):
    """``check`` failing "stability NOT proved for the moving reference" for a
    curve whose linearisation varies along its reference, unless the
    requirements accept the frozen model (``accept_frozen_model``)."""
    import dataclasses

    if reqs.accept_frozen_model or not _frozen_text(task):
        return check
    why = ("stability NOT proved for the moving reference: the curve's linearisation "
           "varies along it and the figures are the frozen model's (see the NOTE); "
           "set accept_frozen_model = true in the requirements to gate on them")
    return dataclasses.replace(check, failures=tuple(check.failures) + (why,))


def _frozen_text(task):
    """The frozen model's caveat of a curve whose linearisation varies along
    its reference (:func:`symbolic.fixture_derive.frozen_note`), or ``""``
    (the paper's tasks by name, and fixtures without it)."""
    from models.fixtures.registry import as_task

    fx = as_task(task)
    if isinstance(fx, str):
        return ""
    from symbolic.fixture_derive import frozen_note

    return frozen_note(fx)


def _notes(task, m):
    """:attr:`MarginCheck.notes` of a design (audit3)."""
    out = [_frozen_text(task),
           (getattr(m, "checks", None) or {}).get("coupled_margins_note", "")]
    return tuple(x for x in out if x)


#: Grid values of a controller range in the gate (each a set of exact stable
#: sets per grid force; the full designs cost 10 s to minutes each).
GATE_VALUES = 5


def _check_controller_design(name, task, user, params, reqs):
    """A design with a controller range: the cheapest setting in it meeting the
    requirements (:func:`analysis.controller_design.recommend_controller`,
    :data:`GATE_VALUES` grid values); it passes only when one is found and
    proved (over an operator box, a phase or delay requirement is sampled and
    so never proved: reported as a failure "not proved", as for margins)."""
    from ..controller_design import recommend_controller

    params.pop("k_d", None)  # designed, not given (make_design refuses a k_d)
    F = float(params.pop("force"))  # the design's forces: 0.5-2 x its force
    gm = 1.0 if reqs.min_gain_margin is None else reqs.min_gain_margin
    r = recommend_controller(task, user, n_values=GATE_VALUES, min_gain_margin=gm,
                             force_range=(0.5 * F, 2.0 * F),
                             min_phase_margin_deg=reqs.min_phase_margin_deg,
                             min_delay_margin_s=reqs.min_delay_margin_s, **params)
    d = r.design
    var = r.variable
    lo, hi = r.values[0], r.values[-1]
    failures = []
    found = d is not None and d.k_d is not None and bool(d.feasible)
    if not found:
        failures.append(f"no {var} in [{lo:g}, {hi:g}] meets the requirements"
                        + (" for every operator in the box" if r.box else "")
                        + ("" if r.certified else " (k_d sets NOT certified)"))
    else:
        for key, label in (("feasibility (stability, gain margin)",
                            "stability and gain margin"),
                           ("phase_margin_deg", "phase margin"),
                           ("delay_margin_s", "delay margin")):
            how = r.proof.get(key)
            need = {"phase_margin_deg": reqs.min_phase_margin_deg,
                    "delay_margin_s": reqs.min_delay_margin_s}.get(key, gm)
            if need is not None and how in ("NOT certified", "sampled"):
                failures.append(f"{label} at {var} = {r.recommended:.6g} not proved "
                                f"for every operator in the box ({how})")
    designed = dict(variable=var, value=r.recommended,
                    k_d=None if d is None else d.k_d, verdict=r.verdict(),
                    proof=dict(r.proof), box={k: list(v) for k, v in r.box.items()})

    def num(x):
        return math.nan if x is None else float(x)

    return MarginCheck(name, found, num(getattr(d, "gain_margin", None)),
                       getattr(d, "lower_gain_margin", None),
                       num(getattr(d, "phase_margin_deg", None)),
                       num(getattr(d, "delay_margin_s", None)), reqs, tuple(failures),
                       num(getattr(d, "spectral_radius", None)), designed)


def check_designs(designs):
    """:func:`check_design` for each design of a file (or an iterable)."""
    if isinstance(designs, DesignFile):
        designs = designs.designs
    return [check_design(d) for d in designs]


def assert_margins(design, *, min_gain_margin=None, min_phase_margin_deg=None,
                   min_delay_margin_s=None, accept_frozen_model=None):
    """Assert that a design is stable and meets margin requirements.

    For use in a user's own test suite.

    Parameters
    ----------
    design : Design or Mapping
        A :class:`Design` or keywords (``task``, ``user`` and any of
        :data:`DESIGN_KEYS`; missing ones from the paper's design).
    min_gain_margin, min_phase_margin_deg, min_delay_margin_s : float, optional
        Requirements (1, deg, s); they override the design's own.
    accept_frozen_model : bool, optional
        ``True`` gates a curve whose linearisation varies along its
        reference on its frozen model's figures (NOT proved for the moving
        reference; :class:`Requirements`); by default such a design fails.

    Returns
    -------
    MarginCheck
        When the design passes.

    Raises
    ------
    AssertionError
        With the report of :func:`format_report` when it fails.
    ValueError, TypeError
        For invalid design keywords or requirements.

    Examples
    --------
    >>> try:
    ...     assert_margins({"task": "path", "user": "human", "k_d": 0.5})
    ... except AssertionError as exc:
    ...     print(str(exc).splitlines()[-1])
    0 of 1 designs pass
    """
    reqs = Requirements(min_gain_margin, min_phase_margin_deg, min_delay_margin_s,
                        accept_frozen_model)
    check = check_design(design, reqs)
    if not check.passed:
        raise AssertionError(format_report([check]))
    return check
