"""The validation's CSV table (``paper_figs/validation.csv``).

:func:`validation_csv_text` (one row per case, validated or excluded),
:func:`write_validation_csv` (atomic) and :func:`read_validation_csv` (the
table back as a result, to draw or summarise without simulating).
"""

from __future__ import annotations

import csv
import io
import math

from .cases import _CASE_KEYWORDS

__all__ = ["validation_csv_text", "write_validation_csv", "read_validation_csv"]


#: Columns of ``paper_figs/validation.csv``.
_CSV_COLUMNS = (
    ("task", "user", "label", "status") + _CASE_KEYWORDS
    + ("kd_linear", "kd_simulated", "rel_disagreement", "rel_disagreement_g",
       "kd_bracket_lo", "kd_bracket_hi", "estimate", "horizon_s", "settle_s",
       "dt_s", "window_samples", "initial_error", "sigma_per_sample", "rho2",
       "crossing_angle_rad", "resolution_g", "rate_sim_lo_per_s",
       "rate_sim_hi_per_s", "rate_lin_lo_per_s", "rate_lin_hi_per_s",
       "n_pieces", "rotation_angle_rad", "kd_linear_rotated",
       "rel_disagreement_rotated", "kd_floquet", "rel_disagreement_floquet",
       "rate_floquet_lo_per_s", "rate_floquet_hi_per_s", "note")
)


def _num(x):
    return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else repr(float(x))


def validation_csv_text(result):
    """The CSV text of a :class:`ValidationResult` (one row per case).

    Validated cases have ``status = validated``; excluded ones
    ``status = excluded`` and the reason in ``note``.  Undefined numbers are
    empty fields.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_CSV_COLUMNS)
    for c in result.cases:
        d = c.case.design()
        w.writerow([c.case.task, c.case.user, c.case.label, "validated"]
                   + [_num(d[k]) for k in _CASE_KEYWORDS]
                   + [_num(c.linear_boundary), _num(c.simulated_boundary),
                      _num(c.rel_disagreement), _num(c.rel_disagreement_g),
                      _num(c.bracket[0]), _num(c.bracket[1]), c.estimate,
                      _num(c.horizon_s), _num(c.settle_s), _num(c.dt), c.window,
                      _num(c.initial_error), _num(c.sigma), _num(c.rho2),
                      _num(c.crossing_angle), _num(c.resolution_g),
                      _num(c.rate_sim[0]), _num(c.rate_sim[1]),
                      _num(c.rate_lin[0]), _num(c.rate_lin[1]), c.n_pieces,
                      _num(c.rotation_angle), _num(c.linear_boundary_rotated),
                      _num(c.rel_disagreement_rotated), _num(c.floquet_boundary),
                      _num(c.rel_disagreement_floquet), _num(c.rate_floquet[0]),
                      _num(c.rate_floquet[1]), c.note])
    for x in result.excluded:
        d = x.case.design()
        w.writerow([x.case.task, x.case.user, x.case.label, "excluded"]
                   + [_num(d[k]) for k in _CASE_KEYWORDS]
                   + [""] * (len(_CSV_COLUMNS) - 4 - len(_CASE_KEYWORDS) - 9)
                   + [len(x.intervals), "", "", "", "", "", "", "", x.reason])
    return buf.getvalue()


def write_validation_csv(result, path):
    """Write :func:`validation_csv_text` to ``path`` atomically.

    A temporary file in the same folder, then :func:`os.replace`.  Returns
    the path.
    """
    from ..io import atomic_write_text

    return atomic_write_text(path, validation_csv_text(result))


def _float(text):
    return float(text) if text not in ("", None) else math.nan


def read_validation_csv(path, *, model):
    """The :class:`ValidationResult` of a table written by
    :func:`write_validation_csv`, for drawing (:func:`plot_validation`) and
    :meth:`ValidationResult.summary` without simulating.

    Parameters
    ----------
    path : str
        The CSV file.
    model : {"canonical", "full"}
        The simulator the table validated (not in the table).

    Returns
    -------
    ValidationResult
        Its cases give back the same CSV text (:func:`validation_csv_text`).
        ``resolved`` is False where the note says "unresolved";
        ``no_transition`` and an infinite disagreement where the search
        found no transition (estimate "failed"); ``linear_model_rotates``
        where no row has a cos-scaled boundary.  What the table does not
        hold is not invented: ``method`` and ``criterion`` name the file,
        ``settings`` is empty, the simulate counts are 0, ``elapsed_s`` nan,
        and an excluded case's stable pieces are nan pairs (the table keeps
        their number only).

    Raises
    ------
    ValueError
        ``model`` not one of the two, or a file without the table's columns
        (named).
    """
    from models.params import paper_design

    from .cases import ValidationCase
    from .results import CaseValidation, ExcludedCase, ValidationResult

    if model not in ("canonical", "full"):
        raise ValueError(f"model={model!r} is not one of ('canonical', 'full')")
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in _CSV_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"{path!r} is not a validation table (no column "
                             f"{', '.join(missing[:3])})")
        rows = list(reader)
    cases, excluded = [], []
    for r in rows:
        base = paper_design(r["task"], r["user"])
        params = tuple((k, float(r[k])) for k in _CASE_KEYWORDS
                       if r[k] != "" and float(r[k]) != base.get(k))
        case = ValidationCase(r["task"], r["user"], params, r["label"])
        if r["status"] == "excluded":
            n = int(r["n_pieces"] or 0)
            excluded.append(ExcludedCase(case, r["note"], ((math.nan, math.nan),) * n))
            continue
        failed = r["estimate"] == "failed"
        note = r["note"]
        side = ""
        if failed:
            side = "stable" if "stable at every gain" in note else "unstable"
        def inf_if(x, failed=failed):   # the search's value for no transition
            return math.inf if failed else x

        f = {k: _float(r[k]) for k in _CSV_COLUMNS if k not in
             ("task", "user", "label", "status", "estimate", "note")}
        cases.append(CaseValidation(
            case=case, linear_boundary=f["kd_linear"], simulated_boundary=f["kd_simulated"],
            bracket=(f["kd_bracket_lo"], f["kd_bracket_hi"]),
            rel_disagreement=inf_if(f["rel_disagreement"]),
            rel_disagreement_g=inf_if(f["rel_disagreement_g"]), estimate=r["estimate"],
            horizon_s=f["horizon_s"], settle_s=f["settle_s"], dt=f["dt_s"],
            window=int(r["window_samples"]), initial_error=f["initial_error"],
            sigma=f["sigma_per_sample"], rho2=f["rho2"], crossing_angle=f["crossing_angle_rad"],
            resolution_g=f["resolution_g"],
            rate_sim=(f["rate_sim_lo_per_s"], f["rate_sim_hi_per_s"]),
            rate_lin=(f["rate_lin_lo_per_s"], f["rate_lin_hi_per_s"]),
            n_pieces=int(r["n_pieces"]), rotation_angle=f["rotation_angle_rad"],
            linear_boundary_rotated=f["kd_linear_rotated"],
            rel_disagreement_rotated=inf_if(f["rel_disagreement_rotated"]),
            note=note, resolved="unresolved" not in note, no_transition=side,
            floquet_boundary=f["kd_floquet"],
            rel_disagreement_floquet=f["rel_disagreement_floquet"],
            rate_floquet=(f["rate_floquet_lo_per_s"], f["rate_floquet_hi_per_s"])))
    rot = [c.rel_disagreement_rotated for c in cases if not math.isnan(c.rel_disagreement_rotated)]
    where = f"read from {path} (the search's settings are not in the table)"
    return ValidationResult(
        cases=tuple(cases), excluded=tuple(excluded),
        max_rel_disagreement=max((c.rel_disagreement for c in cases), default=math.nan),
        max_rel_disagreement_g=max((c.rel_disagreement_g for c in cases), default=math.nan),
        max_rel_disagreement_rotated=max(rot, default=math.nan),
        max_horizon_s=max((c.horizon_s for c in cases), default=0.0),
        method=where, criterion=where,
        linear_model_rotates=not any(math.isfinite(c.linear_boundary_rotated)
                                     for c in cases),
        model=model)
