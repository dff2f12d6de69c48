"""The validation's CSV table (``paper_figs/validation.csv``).

:func:`validation_csv_text` (one row per case, validated or excluded) and
:func:`write_validation_csv` (atomic).
"""

from __future__ import annotations

import csv
import io
import math

from .cases import _CASE_KEYWORDS

__all__ = ["validation_csv_text", "write_validation_csv"]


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
