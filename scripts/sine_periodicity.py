"""Does the simulator settle on its periodic orbit just below the Floquet boundary?

For every sine-path case of a full-simulator validation table
(validation_full.csv, written by ``scripts/validate.py --model full``), runs
the simulator at ``k_d* (1 -/+ rel)`` around the case's Floquet boundary of
the simulator's own orbit (analysis.orbit_floquet; for the operator the
boundary at constant push, i.e. the table's with the push variation's shift
taken out; computed here where the table has none) and decides from the run alone whether it converges to its
periodic orbit (analysis.periodicity).  A case agrees when the lower run
converges and the upper one does not: the simulator's boundary is then
within ``rel`` of the Floquet boundary.  At a ``+1`` crossing a second
S-periodic orbit can take over past the boundary, which a periodicity
verdict cannot tell from the primary one: there a run counts as settling on
the orbit only when, besides converging, its measured half period (frames)
is within ``_P_TOL`` of the primary orbit's own at the same ``k_d``
(analysis.orbit_search.sine_primary_frames, the orbit continued past the
crossing at r = 1); columns ``primary_frames_*`` and ``on_primary_*``.  The
orbit readings are cached under a key that includes a hash of the orbit
modules' source (``_code_version``).  Writes OUT/sine_periodicity.csv.
Example::

    python scripts/sine_periodicity.py --csv paper_figs/validation_full.csv --out paper_figs
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import csv
import functools
import io
import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser,
    add_progress_option,
    dumps,
    out_or_exit,
    exit_main,
    say,
)
from analysis.io import OutputSet  # noqa: E402

_COLUMNS = ("task", "user", "label", "kd_simulated_twins", "kd_floquet",
            "kd_floquet_constant_push", "reading", "bifurcation", "reference",
            "kd_run_lo", "kd_run_hi",
            "converges_lo", "converges_hi", "rate_lo_per_s", "rate_hi_per_s",
            "rms_first_lo_m", "rms_last_lo_m", "rms_first_hi_m", "rms_last_hi_m",
            "half_period_frames", "frames", "agrees", "agrees_nearest_frames",
            "converges_lo_2rel", "converges_hi_2rel", "agrees_2rel",
            "half_period_frames_hi", "primary_frames_lo", "primary_frames_hi",
            "on_primary_lo", "on_primary_hi", "on_primary_lo_2rel", "on_primary_hi_2rel",
            "ratio_lo", "ratio_hi", "ratio_lo_2rel", "ratio_hi_2rel", "agrees_transition",
            "agrees_transition_2rel", "kd_lyapunov", "kd_lyapunov_error",
            "lyapunov_bracket_lo", "lyapunov_bracket_hi", "lyapunov_ended_by",
            "lyapunov_exponent_lo_per_s", "lyapunov_error_lo_per_s",
            "ratio_lyapunov_lo_2rel", "ratio_lyapunov_hi_2rel", "agrees_lyapunov",
            "agrees_lyapunov_2rel", "agrees_lyapunov_transition_2rel", "method",
            "kd_reading", "agrees_reading_2rel", "agrees_reading_transition_2rel",
            "frames_section", "section_lo", "section_hi", "ratio_lo_section",
            "ratio_hi_section", "section_lo_2rel", "section_hi_2rel",
            "ratio_lo_section_2rel", "ratio_hi_section_2rel", "agrees_section",
            "agrees_section_2rel",
            "kd_lyapunov_long", "kd_lyapunov_long_error", "lyapunov_long_bracket_lo",
            "lyapunov_long_bracket_hi", "lyapunov_long_ended_by", "lyapunov_long_horizons",
            "kd_reading_long",
            "tail_state_lo", "tail_state_hi", "tail_state_lo_2rel", "tail_state_hi_2rel",
            "tail_rate_lo_per_s", "tail_rate_hi_per_s", "tail_rate_lo_2rel_per_s",
            "tail_rate_hi_2rel_per_s", "tail_se_lo_per_s", "tail_se_hi_per_s",
            "tail_se_lo_2rel_per_s", "tail_se_hi_2rel_per_s", "tail_rate_q_lo_per_s",
            "tail_rate_q_hi_per_s", "tail_rate_q_lo_2rel_per_s", "tail_rate_q_hi_2rel_per_s",
            "tail_se_q_lo_per_s", "tail_se_q_hi_per_s", "tail_se_q_lo_2rel_per_s",
            "tail_se_q_hi_2rel_per_s", "half_period_frames_tail_hi",
            "half_period_frames_tail_hi_2rel", "primary_frames_tail_hi",
            "primary_frames_tail_hi_2rel", "agrees_tail", "agrees_tail_2rel",
            "tail_states_long", "agrees_tail_long", "agrees_tail_long_2rel")

#: The section columns (:func:`_section_fill`): the simulator at
#: ``kd_reading (1 -/+ rel)`` and ``(1 -/+ 2 rel)`` from its start, every row
#: at the longest horizon (``--max-frames``), read by
#: analysis.periodicity.section_verdict (on the S-symmetric motion below:
#: deviation at equal position along the path under 1e-3 of the error;
#: left it above: the deviation D at least 0.1 of the error, or diverged),
#: with the +1 crossings' primary-orbit check of :func:`_verdict` on the
#: orbit-reading rows.
_SECTION_COLUMNS = _COLUMNS[_COLUMNS.index("frames_section"):
                            _COLUMNS.index("agrees_section_2rel") + 1]

#: The tail columns (:func:`_tail_fill`; analysis.periodicity.tail_verdict,
#: the rule stated in its module docstring): the same runs as the section
#: columns, each read by one state (on / converging / left / undecided);
#: ``*_long``: the Lyapunov reading of the ``method`` rule's rows again with
#: the horizon lengthened at undecided evaluations (12 000, then 24 000, then
#: 48 000 frames: :data:`_LYAP_EXTEND`), and the tail verdict at the reading
#: that gives (``kd_reading_long``; the orbit reading's rows unchanged).
_TAIL_COLUMNS = _COLUMNS[_COLUMNS.index("kd_lyapunov_long"):]

#: The horizon rule of the Lyapunov reading (analysis.orbit_lyapunov.
#: lyapunov_boundary's ``extend``): an evaluation undecided at 12 000 frames
#: (on the motion, ``|exponent| <= error``) is repeated at 24 000, then
#: 48 000 frames.
_LYAP_EXTEND = (24000, 48000)

#: The reading each row's agreement rests on (column ``method``): the
#: orbit's Floquet reading, except where no periodic orbit of a whole frame
#: count stands (the reading is "orbit lost", or was continued at r = 1
#: between two counts because the nearest count lost it) or the orbit
#: reading agrees with the simulator within 2 rel only by the transition
#: reading (the simulator never settles to 1e-3 there): the zero of the top
#: transverse Lyapunov exponent along the trajectory
#: (analysis.orbit_lyapunov), bracketed by the simulator in the same way.
_METHOD_ORBIT = "orbit Floquet reading"
_METHOD_LYAP = ("transverse Lyapunov exponent's zero along the trajectory (the orbit "
                "reading is {why})")

#: Largest relative difference of the simulator's measured half period (in
#: frames) from the primary orbit's (at r = 1, analysis.orbit_search.
#: sine_primary_frames) read as "settled on the primary orbit": measured
#: 1e-6 to 1e-4 where the simulator converges below a crossing (c_tau 0.6,
#: 4 N, two frames, one tick, k_d 0.16687: 171.070 against 171.071); the
#: orbit that takes over past a +1 crossing differs by 3e-3 to 6e-3
#: (c_tau 0.3, 4 N, two frames: 154.69 against 154.1 at k_d 0.0710).
_P_TOL = 5e-4


def _parser():
    p = Parser(prog="sine_periodicity.py",
               description="The simulator at k_d* (1 -/+ rel) around the sine path's "
                           "Floquet boundaries of a full-simulator validation table: "
                           "does each run settle on its periodic orbit?")
    p.add_argument("--csv", default=os.path.join("paper_figs", "validation_full.csv"),
                   help="validation table with kd_floquet (default "
                        "paper_figs/validation_full.csv)")
    p.add_argument("--out", default=os.path.join("out", "paper_figs"),
                   help="output folder for sine_periodicity.csv (default out/paper_figs)")
    p.add_argument("--rel", type=float, default=0.005,
                   help="relative half-width in k_d, in (0, 0.1] (default 0.005)")
    p.add_argument("--max-frames", type=int, default=48000,
                   help="longest run in camera frames, in [100, 200000] (default 48000: "
                        "1600 s at 30 Hz; near a boundary the orbit's multiplier is near "
                        "1 and the run converges at 1e-3 /s)")
    p.add_argument("--cases", choices=("csv", "full"), default="csv",
                   help="csv: the sine cases of --csv with its kd_floquet (default); "
                        "full: every sine case of validation_cases('full'), the Floquet "
                        "boundary computed here")
    p.add_argument("--workers", type=int, default=1,
                   help="processes for the Floquet boundaries of --cases full, in "
                        "[1, 16] (default 1)")
    p.add_argument("--match", action="append", default=None, metavar="TEXT",
                   help="only the cases whose 'user label' contains TEXT (repeatable: "
                        "any of them), e.g. --match 'perfect c_tau=0.6, force=4'")
    p.add_argument("--cache", default=None, metavar="FILE",
                   help="--cases full: JSON-lines file of the orbit readings, reused "
                        "and appended to as they arrive (a stopped run resumes)")
    p.add_argument("--cached-only", action="store_true",
                   help="with --cache: only the cases whose readings are in it (the "
                        "part of a stopped run that is done)")
    p.add_argument("--rows", default=None, metavar="LIST",
                   help="--cases full: only these sine cases, 1-based in the order of "
                        "validation_cases('full') and of sine_periodicity.csv: numbers and "
                        "ranges, e.g. 18,27,67-156")
    p.add_argument("--update", default=None, metavar="CSV",
                   help="write the table of CSV (a sine_periodicity.csv) with the rows "
                        "computed here replacing its rows of the same user and label "
                        "(its other rows kept as they are, new columns blank there)")
    p.add_argument("--no-lyapunov", action="store_true",
                   help="skip the Lyapunov reading of the orbit-lost and transition-only "
                        "rows")
    p.add_argument("--section", default=None, metavar="CSV",
                   help="only the section columns: read CSV (a sine_periodicity.csv), run "
                        "the section criterion's simulator runs at its kd_reading (rows of "
                        "--rows, default all) and write it to OUT with those columns "
                        "filled (its other columns as they are)")
    p.add_argument("--no-section", action="store_true",
                   help="skip the section columns (left blank)")
    p.add_argument("--tail", default=None, metavar="CSV",
                   help="only the tail columns: read CSV (a sine_periodicity.csv), run the "
                        "tail criterion (analysis.periodicity.tail_verdict) on the section "
                        "criterion's runs at its kd_reading and the Lyapunov reading with "
                        "the lengthened horizon on the method rule's rows (rows of --rows, "
                        "default all); write it to OUT with those columns filled (its "
                        "other columns as they are)")
    p.add_argument("--no-tail", action="store_true",
                   help="skip the tail columns (left blank)")
    p.add_argument("--lyapunov-cache", default=None, metavar="FILE",
                   help="with --tail: JSON-lines file of the tail columns' Lyapunov "
                        "readings, reused and appended to (keyed on orbit_lyapunov.py's "
                        "and orbit_floquet.py's code)")
    p.add_argument("--json", action="store_true", help="print one JSON summary")
    add_progress_option(p)
    return p


def _num(x):
    return "" if not (isinstance(x, float) and math.isfinite(x)) else repr(x)


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return [r for r in csv.DictReader(fh)
                if r.get("task") == "path" and r.get("status") == "validated"]


def _parse_rows(text, last=None):
    """``"18,27,67-156"`` -> the set of row numbers (1-based, at most
    ``last`` when given); ValueError naming what is wrong."""
    out = set()
    for part in text.split(","):
        part = part.strip()
        a, sep, b = part.partition("-")
        try:
            lo, hi = int(a), int(b if sep else a)
        except ValueError:
            raise ValueError(f"has {part!r}, not a number or FIRST-LAST") from None
        if not (1 <= lo <= hi):
            raise ValueError(f"has {part!r}: needs 1 <= FIRST <= LAST")
        if last is not None and hi > last:
            raise ValueError(f"has {part!r}: the full grid has {last} sine cases "
                             f"(rows 1 to {last})")
        out.update(range(lo, hi + 1))
    return out


def _lyapunov_job(job):
    import warnings

    from analysis.orbit_lyapunov import lyapunov_boundary

    user, kw, start = job
    warnings.simplefilter("ignore", RuntimeWarning)
    try:
        return lyapunov_boundary(start, user, **kw)
    except (ArithmeticError, ValueError) as exc:
        return str(exc)


def _lyapunov_stage(rows, cases, kd_ref, res, wide, primary, args):
    """The Lyapunov reading (analysis.orbit_lyapunov.lyapunov_boundary, from
    3 % below the orbit reading) of the rows of :data:`_METHOD_LYAP`'s rule
    (orbit lost, continued at r = 1 between two counts, or within 2 rel by
    the transition reading only), and the simulator's runs at it (rel and 2
    rel).  Returns ``{row: dict}``."""
    todo = []
    for i, r in enumerate(rows):
        reading = r.get("reading", "crossing")
        if not math.isfinite(kd_ref[i]):
            continue
        why = None
        if reading == "orbit lost":
            why = "orbit lost"
        elif r.get("orbit_reference", "").startswith("interpolated to r = 1 between"):
            why = ("continued at r = 1 between two whole frame counts: the nearest "
                   "count lost its orbit")
        elif res[i] is not None:
            pf = primary.get(i, [math.nan] * 4)
            on = [_on_primary(run, f) for run, f in zip(res[i] + wide[i], pf)]
            ok2 = (_verdict(*res[i], on[0], on[1])
                   or _verdict(*wide[i], on[2], on[3]))
            okt2 = (_verdict(*res[i], on[0], on[1], transition=True)
                    or _verdict(*wide[i], on[2], on[3], transition=True))
            if okt2 and not ok2:
                why = "within 2 rel by the transition reading only"
        if why is not None:
            todo.append((i, why))
    if not todo:
        return {}
    jobs = [(cases[i].user, _orbit_kw(cases[i]), 0.97 * kd_ref[i]) for i, _w in todo]
    if args.workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=args.workers) as ex:
            found = list(ex.map(_lyapunov_job, jobs))
    else:
        found = [_lyapunov_job(j) for j in jobs]
    out = {}
    ok = [(i, why, b) for (i, why), b in zip(todo, found) if not isinstance(b, str)]
    for (i, why), b in zip(todo, found):
        if isinstance(b, str):
            out[i] = {"why": why, "error": b, "agrees_2rel": None}
    if ok:
        # near the exponent's zero the lower run converges slowly: the
        # longest horizon (a nominal rate that max_frames caps)
        one, two = _slow_brackets([cases[i] for i, _w, _b in ok],
                                  [b.kd_star for _i, _w, b in ok], args)
        for (i, why, b), p1, p2 in zip(ok, one, two):
            a2 = bool(p1 is not None and _verdict(*p1, None, None)) or bool(
                p2 is not None and _verdict(*p2, None, None))
            t2 = bool(p1 is not None and _verdict(*p1, None, None, transition=True)) or bool(
                p2 is not None and _verdict(*p2, None, None, transition=True))
            low = b.evaluations[[e.k_d for e in b.evaluations].index(b.bracket[0])]
            out[i] = {"why": why, "b": b, "one": p1, "two": p2,
                      "agrees": bool(p1 is not None and _verdict(*p1, None, None)),
                      "agrees_2rel": a2, "agrees_transition_2rel": t2, "low": low}
    return out


def _lyap_cells(lr, reading, ok2, okt2, kc):
    """The Lyapunov columns and the reading the row rests on (``method``)."""
    if lr is None:
        return [""] * 12 + [_METHOD_ORBIT, _num(kc), ok2, okt2]
    if "b" not in lr:
        return ([""] * 4 + [f"failed: {lr['error']}"] + [""] * 7
                + [_METHOD_ORBIT + f" (Lyapunov reading failed; the orbit reading is "
                   f"{lr['why']})", _num(kc), ok2, okt2])
    b, p2 = lr["b"], lr["two"]
    return ([_num(b.kd_star), _num(b.kd_error), _num(b.bracket[0]), _num(b.bracket[1]),
             b.ended_by, _num(lr["low"].exponent), _num(lr["low"].error),
             _num(p2[0].ratio) if p2 else "", _num(p2[1].ratio) if p2 else "",
             lr["agrees"], lr["agrees_2rel"], lr["agrees_transition_2rel"],
             _METHOD_LYAP.format(why=lr["why"]), _num(b.kd_star), lr["agrees_2rel"],
             lr["agrees_transition_2rel"]])


def _merge(old_path, new_text):
    """The table of ``old_path`` with the rows of ``new_text`` (same user and
    label) replacing its own; its other rows kept, the new columns blank
    there, except ``method``/``kd_reading``/``agrees_reading_*`` from the
    orbit reading."""
    with open(old_path, newline="", encoding="utf-8") as fh:
        old = list(csv.DictReader(fh))
    new = {(r["user"], r["label"]): r for r in csv.DictReader(io.StringIO(new_text))}
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_COLUMNS, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    seen = set()
    for r in old:
        key = (r["user"], r["label"])
        if key in new:
            w.writerow(new[key])
            seen.add(key)
            continue
        row = {c: r.get(c, "") for c in _COLUMNS}
        if not row["method"]:
            row.update(method=_METHOD_ORBIT, kd_reading=r.get("kd_floquet_constant_push", ""),
                       agrees_reading_2rel=r.get("agrees_2rel", ""),
                       agrees_reading_transition_2rel=r.get("agrees_transition_2rel", ""))
        w.writerow(row)
    for key, r in new.items():
        if key not in seen:
            w.writerow(r)
    return buf.getvalue()


def _orbit_job(job):
    import warnings

    from analysis.orbit_floquet import sine_orbit_boundary

    user, kw, rel = job
    warnings.simplefilter("ignore", RuntimeWarning)
    try:
        # xtol 1e-4 in ln g: 1e-4 (1 - k_d) in k_d, a hundredth of the
        # bracket's half-width
        b = sine_orbit_boundary(user, xtol=1e-4, **kw)
    except (ArithmeticError, ValueError) as exc:
        return math.nan, None, str(exc), "none", "", ""
    kd = b.kd_star
    ref = "" if b.reference == "nearest whole frame count" else b.reference
    if b.kind != "crossing":
        # the orbit's window ends with the orbit: its phase multiplier is near
        # 1 there (0.9986 at c_tau 0.6, 4 N, one frame, one tick), the run
        # converges slowly (-0.025 /s measured at 0.5 % below): the longest
        # horizon (a nominal rate that the cap max_frames overrides)
        return kd, -1e-4, "", b.kind, b.bifurcation, ref
    # the exponent at the lower run (its horizon), linear in ln g from the
    # crossing's stable bracket end to 0 at the crossing
    (ka, _), (la, _) = b.bracket, b.log_rho_bracket
    x, xa, xs = (math.log(k / (1 - k)) for k in (kd * (1 - rel), ka, kd))
    half_period = float(b.at_star.frames) * kw.get("sensor_period", 1 / 30)   # M frames (s)
    rate = None
    if xs > xa and la < 0:
        rate = la * (xs - x) / (xs - xa) / half_period
    return kd, rate, "", b.kind, b.bifurcation, ref


def _code_hash(texts):
    """Hash of Python sources' syntax trees with the docstrings dropped (so
    comments and docstrings do not count)."""
    import ast
    import hashlib

    h = hashlib.sha256()
    for text in texts:
        tree = ast.parse(text)
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                    and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                node.body = body[1:] or [ast.Pass()]
        h.update(ast.dump(tree).encode())
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def _code_version():
    """:func:`_code_hash` of the orbit modules: a cached reading is reused
    only with the code that made it (the cache lines of the 66 rows of
    bb67bd9 predate 5bee180 and have no such key)."""
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "analysis")
    texts = []
    for name in ("orbit_floquet.py", "orbit_search.py"):
        with open(os.path.join(root, name), encoding="utf-8") as fh:
            texts.append(fh.read())
    return _code_hash(texts)


def _on_primary(run, frames_p):
    """Is the run's half period within ``_P_TOL`` of the primary orbit's
    ``frames_p``?  None where the primary orbit was not continued (nan)."""
    if not math.isfinite(frames_p):
        return None
    return bool(math.isfinite(run.half_period_frames) and abs(
        run.half_period_frames - frames_p) <= _P_TOL * frames_p)


def _table_text(rows):
    """``rows`` (dicts) as a sine_periodicity.csv text: the columns of
    :data:`_COLUMNS`, empty where a row has none, other keys left out."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_COLUMNS, lineterminator="\n", extrasaction="ignore",
                       restval="")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _rows_to_fill(text, rows, columns):
    """The table ``text`` as dicts, and its rows to fill: ``(index, case,
    kd_reading)`` of the 1-based positions ``rows`` (all when None) whose
    case is a sine case with a reading in (0, 1); the others of ``rows``
    get ``columns`` emptied."""
    table = list(csv.DictReader(io.StringIO(text)))
    by_key = {(c.user, c.label or "defaults"): c for c in _sine_cases()}
    todo = []
    for n, r in enumerate(table, 1):
        if rows is not None and n not in rows:
            continue
        case = by_key.get((r["user"], r["label"]))
        try:
            kd = float(r.get("kd_reading", ""))
        except ValueError:
            kd = math.nan
        if case is None or not (0 < kd < 1):
            for c in columns:
                r[c] = ""
            continue
        todo.append((n - 1, case, kd))
    return table, todo


def _primary_at_runs(todo, table, one, two, workers):
    """The primary orbit's half periods at the four runs' ``k_d`` of the rows
    of ``todo`` that rest on an orbit reading at a +1 crossing
    (:func:`_primary_job`, in ``workers`` processes): ``(primary, kds)``,
    both keyed by the position in ``todo``."""
    plus = [t for t, (i, _c, _k) in enumerate(todo)
            if table[i].get("method", "") == _METHOD_ORBIT
            and table[i].get("bifurcation", "").startswith("+1")
            and one[t] is not None and two[t] is not None]
    kds = {t: [one[t][0].k_d, one[t][1].k_d, two[t][0].k_d, two[t][1].k_d] for t in plus}
    jobs = [(todo[t][1].user, _orbit_kw(todo[t][1]), kds[t]) for t in plus]
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as ex:
            res = list(ex.map(_primary_job, jobs))
    else:
        res = [_primary_job(j) for j in jobs]
    return dict(zip(plus, res)), kds


def _section_fill(text, args, rows=None):
    """The table ``text`` (a sine_periodicity.csv) with the section columns
    of its rows filled (``rows``: only those 1-based positions; the others
    keep what they have): the simulator at ``kd_reading (1 -/+ rel)`` and
    ``(1 -/+ 2 rel)`` (analysis.periodicity.periodicity_bracket, its start,
    ``args.max_frames`` frames for every row), the verdict
    analysis.periodicity.section_verdict with the primary-orbit check of
    :func:`_verdict` where the row rests on an orbit reading at a +1
    crossing.  Returns ``(text, summary dict)``."""
    table, todo = _rows_to_fill(text, rows, _SECTION_COLUMNS)
    if todo:
        one, two = _slow_brackets([c for _i, c, _k in todo], [k for _i, _c, k in todo],
                                  args)
        primary, _kds = _primary_at_runs(todo, table, one, two, args.workers)
        for t, (i, _c, _k) in enumerate(todo):
            r = table[i]
            if one[t] is None or two[t] is None:
                for c in _SECTION_COLUMNS:
                    r[c] = ""
                r["agrees_section"] = r["agrees_section_2rel"] = False
                continue
            (lo, hi), (lo2, hi2) = one[t], two[t]
            pf = primary.get(t, [math.nan] * 4)
            on = [_on_primary(run, f) for run, f in zip((lo, hi, lo2, hi2), pf)]
            a1 = _verdict(lo, hi, on[0], on[1], section=True)
            a2 = a1 or _verdict(lo2, hi2, on[2], on[3], section=True)
            r.update(frames_section=lo.frames, section_lo=_num(lo.section),
                     section_hi=_num(hi.section), ratio_lo_section=_num(lo.ratio),
                     ratio_hi_section=_num(hi.ratio), section_lo_2rel=_num(lo2.section),
                     section_hi_2rel=_num(hi2.section), ratio_lo_section_2rel=_num(lo2.ratio),
                     ratio_hi_section_2rel=_num(hi2.ratio), agrees_section=a1,
                     agrees_section_2rel=a2)
    text = _table_text(table)
    done = [r for r in table if r.get("agrees_section_2rel", "") != ""]
    ok = [r for r in done if str(r["agrees_section_2rel"]) == "True"]
    summary = {"n_section": len(done), "n_agree_section_2rel": len(ok),
               "n_agree_section": sum(str(r["agrees_section"]) == "True" for r in done),
               "disagree_section_2rel": [f"{r['user']} {r['label']}" for r in done
                                         if str(r["agrees_section_2rel"]) != "True"],
               "section_criterion": (
                   "agrees_section: the simulator from its start at kd_reading (1 - rel) "
                   "is on the S-symmetric motion (deviation at equal position along the "
                   "path, last half of the run, under 1e-3 of the error; not diverged) "
                   "and at kd_reading (1 + rel) has left it (the deviation D at least 0.1 "
                   "of the error, or diverged); _2rel: at rel or 2 rel; +1 crossings of "
                   "orbit-reading rows also need the primary orbit's half period below "
                   "and another above as in 'agrees'")}
    return text, summary


def _slow_brackets(cases, kds, args):
    """The simulator runs of the section criterion for ``cases`` at ``kds``:
    analysis.periodicity.periodicity_bracket at ``kd (1 -/+ rel)`` and ``kd
    (1 -/+ 2 rel)`` (``rel = args.rel``), every run the longest horizon
    (``args.max_frames`` frames: a nominal rate of -1e-4 /s that it caps).
    Returns ``(one, two)``, a bracket (or None) per case each."""
    from analysis.periodicity import periodicity_bracket

    slow = [-1e-4] * len(cases)
    one = periodicity_bracket(cases, kds, rel=args.rel, rate_ref=slow,
                              max_frames=args.max_frames)
    two = periodicity_bracket(cases, kds, rel=2 * args.rel, rate_ref=slow,
                              max_frames=args.max_frames)
    return one, two


def _extrapolated_primary(pf, kds):
    """The primary orbit's half period (frames) at the upper runs: its own
    where it is continued there (``pf`` finite), else the line through its
    half periods at the two lower runs' ``k_d`` (``pf`` and ``kds`` ordered
    lo, hi, lo2, hi2).  Returns ``[hi, hi2]`` (nan where neither)."""
    lo, hi, lo2, hi2 = (float(f) for f in pf)
    klo, khi, klo2, khi2 = (float(k) for k in kds)
    out = []
    for f, k in ((hi, khi), (hi2, khi2)):
        if not math.isfinite(f) and math.isfinite(lo) and math.isfinite(lo2) and klo != klo2:
            f = lo + (lo - lo2) * (k - klo) / (klo - klo2)
        out.append(f)
    return out


def _lyap_key(job):
    user, kw, start = job
    return dumps({"user": user, "start": float(start), "code": _lyap_code_version(),
                  **{k: (list(v) if isinstance(v, tuple) else float(v))
                     for k, v in sorted(kw.items())}})


@functools.lru_cache(maxsize=1)
def _lyap_code_version():
    """:func:`_code_hash` of analysis/orbit_lyapunov.py and orbit_floquet.py."""
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir, "analysis")
    texts = []
    for name in ("orbit_lyapunov.py", "orbit_floquet.py"):
        with open(os.path.join(root, name), encoding="utf-8") as fh:
            texts.append(fh.read())
    return _code_hash(texts)


def _lyap_summary(b):
    """The fields of a LyapunovBoundary the tail columns keep (or the
    failure's text)."""
    if isinstance(b, str):
        return {"error": b}
    frames = [e.frames for e in b.evaluations]
    return {"kd_star": b.kd_star, "kd_error": b.kd_error, "bracket": list(b.bracket),
            "ended_by": b.ended_by, "note": b.note,
            "horizons": ", ".join(f"{f}: {frames.count(f)}" for f in sorted(set(frames)))}


def _long_lyapunov(jobs, workers, cache):
    """lyapunov_boundary with :data:`_LYAP_EXTEND` over ``jobs`` (``(user,
    kw, start)``), through the JSON-lines ``cache`` when given."""
    import json

    done = _read_cache(cache, lambda d: d["result"])
    todo = [j for j in jobs if _lyap_key(j) not in done]
    if workers > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as ex:
            found = list(ex.map(_lyapunov_job, todo))
    else:
        found = [_lyapunov_job(j) for j in todo]
    for j, b in zip(todo, found):
        done[_lyap_key(j)] = res = _lyap_summary(b)
        if cache:
            with open(cache, "a", encoding="utf-8") as fh:
                fh.write(json.dumps({"key": _lyap_key(j), "result": res}, default=float)
                         + "\n")
    return [done[_lyap_key(j)] for j in jobs]


def _tail_fill(text, args, rows=None):
    """The table ``text`` with the tail columns of its rows filled (``rows``:
    1-based positions; the others keep theirs): the runs of the section
    columns (analysis.periodicity.periodicity_bracket at ``kd_reading (1 -/+
    rel)`` and ``(1 -/+ 2 rel)``, ``args.max_frames`` frames) read by
    analysis.periodicity.tail_verdict, with the primary orbit's half period
    (:func:`_extrapolated_primary`) at the +1 crossings of orbit-reading
    rows; the Lyapunov reading of the ``method`` rule's rows again with
    :data:`_LYAP_EXTEND`, and where it moves, the runs and the verdict at it
    (``*_long``).  The old columns are not written; where the rerun's
    section cells differ from the table's they are counted
    (``section_cells_differing``).  Returns ``(text, summary dict)``."""
    from analysis.periodicity import tail_state, tail_verdict

    table, todo = _rows_to_fill(text, rows, _TAIL_COLUMNS)
    # the Lyapunov reading with the lengthened horizon, on the rule's rows
    lrows = [t for t, (i, _c, _k) in enumerate(todo)
             if table[i].get("method", "").startswith("transverse Lyapunov")]
    ljobs = []
    for t in lrows:
        i, case, _k = todo[t]
        start = 0.97 * float(table[i]["kd_floquet_constant_push"])
        ljobs.append((case.user, dict(_orbit_kw(case), extend=_LYAP_EXTEND), start))
    lres = dict(zip(lrows, _long_lyapunov(ljobs, args.workers,
                                                     getattr(args, "lyapunov_cache", None))))
    long_kd = {}
    for t, d in lres.items():
        if "kd_star" in d and float(d["kd_star"]) != todo[t][2]:
            long_kd[t] = float(d["kd_star"])
    n_diff = 0
    if todo:
        one, two = _slow_brackets([c for _i, c, _k in todo], [k for _i, _c, k in todo],
                                  args)
        mv = sorted(long_kd)
        one_l, two_l = {}, {}
        if mv:
            one_l, two_l = (dict(zip(mv, b)) for b in _slow_brackets(
                [todo[t][1] for t in mv], [long_kd[t] for t in mv], args))
        primary, pkds = _primary_at_runs(todo, table, one, two, args.workers)
        for t, (i, _c, kd) in enumerate(todo):
            r = table[i]
            d = lres.get(t)
            lyap_cells = dict.fromkeys(_TAIL_COLUMNS[:6], "")
            if d is not None and "kd_star" in d:
                lyap_cells.update(kd_lyapunov_long=_num(float(d["kd_star"])),
                                  kd_lyapunov_long_error=_num(float(d["kd_error"])),
                                  lyapunov_long_bracket_lo=_num(float(d["bracket"][0])),
                                  lyapunov_long_bracket_hi=_num(float(d["bracket"][1])),
                                  lyapunov_long_ended_by=d["ended_by"],
                                  lyapunov_long_horizons=d["horizons"])
            elif d is not None:
                lyap_cells["lyapunov_long_ended_by"] = f"failed: {d['error']}"
            r.update(lyap_cells)
            r["kd_reading_long"] = _num(long_kd.get(t, kd))
            if one[t] is None or two[t] is None:
                for c in _TAIL_COLUMNS[7:]:
                    r[c] = ""
                r["agrees_tail"] = r["agrees_tail_2rel"] = False
                r["agrees_tail_long"] = r["agrees_tail_long_2rel"] = False
                continue
            (lo, hi), (lo2, hi2) = one[t], two[t]
            runs = (lo, hi, lo2, hi2)
            # the rerun's section cells against the table's (the same runs)
            for name, v in (("section_lo", lo.section), ("section_hi", hi.section),
                            ("section_lo_2rel", lo2.section),
                            ("section_hi_2rel", hi2.section)):
                if r.get(name, "") not in ("", _num(v)):
                    n_diff += 1
            pf = primary.get(t, [math.nan] * 4)
            ph = _extrapolated_primary(pf, pkds[t]) if t in primary else [math.nan] * 2
            on = [_on_primary(lo, pf[0]), _on_primary(hi, ph[0]),
                  _on_primary(lo2, pf[2]), _on_primary(hi2, ph[1])]
            a1 = tail_verdict(lo, hi, on[0], on[1])
            a2 = a1 or tail_verdict(lo2, hi2, on[2], on[3])
            sfx = ("lo", "hi", "lo_2rel", "hi_2rel")
            for run, x in zip(runs, sfx):
                rt, se, rq, seq = run.tail[:4]
                r[f"tail_state_{x}"] = tail_state(run)
                r[f"tail_rate_{x}_per_s"] = _num(float(rt))
                r[f"tail_se_{x}_per_s"] = _num(float(se))
                r[f"tail_rate_q_{x}_per_s"] = _num(float(rq))
                r[f"tail_se_q_{x}_per_s"] = _num(float(seq))
            r.update(half_period_frames_tail_hi=_num(hi.half_period_frames),
                     half_period_frames_tail_hi_2rel=_num(hi2.half_period_frames),
                     primary_frames_tail_hi=_num(ph[0]),
                     primary_frames_tail_hi_2rel=_num(ph[1]),
                     agrees_tail=a1, agrees_tail_2rel=a2)
            if t in long_kd and one_l.get(t) is not None and two_l.get(t) is not None:
                (llo, lhi), (llo2, lhi2) = one_l[t], two_l[t]
                b1 = tail_verdict(llo, lhi)
                b2 = b1 or tail_verdict(llo2, lhi2)
                r["tail_states_long"] = "/".join(tail_state(x) for x in (llo, lhi, llo2, lhi2))
            elif t in long_kd:
                b1 = b2 = False
                r["tail_states_long"] = "no run"
            else:
                b1, b2 = a1, a2
                r["tail_states_long"] = ""
            r.update(agrees_tail_long=b1, agrees_tail_long_2rel=b2)
    text = _table_text(table)
    done = [r for r in table if r.get("agrees_tail_2rel", "") not in ("", None)]

    def yes(r, c):
        return str(r.get(c, "")) == "True"

    summary = {"n_tail": len(done),
               "n_agree_tail": sum(yes(r, "agrees_tail") for r in done),
               "n_agree_tail_2rel": sum(yes(r, "agrees_tail_2rel") for r in done),
               "n_agree_tail_long": sum(yes(r, "agrees_tail_long") for r in done),
               "n_agree_tail_long_2rel": sum(yes(r, "agrees_tail_long_2rel") for r in done),
               "disagree_tail_long_2rel": [f"{r['user']} {r['label']}" for r in done
                                           if not yes(r, "agrees_tail_long_2rel")],
               "section_cells_differing": n_diff,
               "tail_criterion": (
                   "agrees_tail: analysis.periodicity.tail_verdict on the section "
                   "columns' runs: below 'on' (sigma < 1e-3, not growing) or "
                   "'converging' (sigma decaying beyond 3 standard errors over the last "
                   "half and its second half, ln sigma falling by 0.1 or more over each, "
                   "D < 0.1), above 'left' (diverged, or sigma "
                   ">= 1e-3 and not decaying); +1 crossings of orbit-reading rows: a "
                   "settled run off the primary orbit's half period (5e-4) has left it; "
                   "undecided never agrees; _long: at the Lyapunov reading with the "
                   "horizon lengthened at undecided evaluations (24 000, 48 000 frames)")}
    return text, summary


def _verdict(lo, hi, plo, phi, transition=False, section=False):
    """The lower run settles on the primary orbit and the upper one does not
    (``plo``, ``phi`` from :func:`_on_primary`: False means on another orbit,
    None unknown, where the plain verdict stands).  ``transition``: the
    reading of :func:`analysis.periodicity.transition_verdict` (near periodic
    below, left the orbit above) instead of convergence to 1e-3;
    ``section``: that of :func:`analysis.periodicity.section_verdict` (on the
    S-symmetric motion at equal position below, left above)."""
    from analysis.periodicity import _left_orbit, _near_periodic, _on_symmetric

    if section:
        below, above_left = _on_symmetric(lo), _left_orbit(hi)
    elif transition:
        below, above_left = _near_periodic(lo), _left_orbit(hi)
    else:
        below, above_left = lo.converges, not hi.converges
    return bool(below and plo is not False and (above_left or phi is False))


def _primary_job(job):
    import warnings

    from analysis.orbit_search import sine_primary_frames

    user, kw, kds = job
    warnings.simplefilter("ignore", RuntimeWarning)
    try:
        res = sine_primary_frames(user, kds, **kw)
    except (ArithmeticError, ValueError):
        return [math.nan] * len(kds)
    return [math.nan if u is None else float(u.frames) for u in res]


def _matches(user, label, match):
    return match is None or any(m in f"{user} {label}" for m in match)


def _job_key(job):
    user, kw, rel = job
    return dumps({"user": user, "rel": rel, "code": _code_version(),
                  **{k: float(v) for k, v in sorted(kw.items())}})


def _read_cache(cache, entry):
    """``{key: entry(line)}`` over the lines of the JSON-lines file ``cache``
    (``{}`` when it is None or does not exist); a line that is not JSON, has
    no hashable ``"key"``, or that ``entry`` refuses (ValueError, KeyError,
    TypeError) is skipped."""
    import json

    done = {}
    if cache and os.path.exists(cache):
        with open(cache, encoding="utf-8") as fh:
            for line in fh:
                try:
                    d = json.loads(line)
                    done[d["key"]] = entry(d)
                except (ValueError, KeyError, TypeError):
                    continue
    return done


def _cache_keys(cache):
    return set(_read_cache(cache, lambda d: None))


def _cached_jobs(jobs, workers, cache):
    """:func:`_orbit_job` over ``jobs``; with ``cache`` (a JSON-lines file)
    the results found there are reused and each new one is appended as it
    arrives (a run that is stopped resumes)."""
    import json

    done = _read_cache(cache, lambda d: tuple(d["result"]))
    todo = [j for j in jobs if _job_key(j) not in done]

    def keep(job, res):
        done[_job_key(job)] = res
        if cache:
            with open(cache, "a", encoding="utf-8") as fh:
                fh.write(json.dumps({"key": _job_key(job), "result": list(res)},
                                    default=float) + "\n")

    if workers > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as ex:
            for job, res in zip(todo, ex.map(_orbit_job, todo)):
                keep(job, res)
    else:
        for job in todo:
            keep(job, _orbit_job(job))
    out = []
    for j in jobs:
        kd, rate, err, kind, bif, ref = done[_job_key(j)]
        out.append((float(kd) if kd is not None else math.nan,
                    None if rate is None else float(rate), err, kind, bif, ref))
    return out


def _orbit_kw(case):
    """The orbit search's keywords of a validation case: its design's timing,
    law and push, and the human's gain and delay for the operator only."""
    d = case.design()
    kw = {k: d[k] for k in ("c", "c_tau", "force", "servo_period", "servo_delay",
                            "sensor_period", "sensor_latency", "error_scale")}
    if case.user == "human":
        kw.update(human_gain=d["human_gain"], human_delay=d["human_delay"])
    return kw


def _sine_cases():
    """The full grid's sine cases, in the order of ``--rows``."""
    from analysis.validate import validation_cases

    return [c for c in validation_cases("full") if c.task == "path"
            and dict(c.params).get("c_tau", 0.0) < 1.0]


def _full_rows(rel, workers, match=None, cache=None, cached_only=False, rows=None):
    """Rows for ``--cases full``: every sine case of the full grid with a
    boundary in (0, 1) (``rows``: only those whose 1-based positions are in
    the set), its constant-push orbit boundary and the Floquet
    exponent at the lower run (the horizon)."""
    cases = _sine_cases()
    if rows is not None:
        cases = [c for n, c in enumerate(cases, 1) if n in rows]
    cases = [c for c in cases if _matches(c.user, c.label or "defaults", match)]
    jobs = []
    for c in cases:
        jobs.append((c.user, _orbit_kw(c), rel))
    if cached_only:
        have = _cache_keys(cache)
        keep = [i for i, j in enumerate(jobs) if _job_key(j) in have]
        cases, jobs = [cases[i] for i in keep], [jobs[i] for i in keep]
    out = _cached_jobs(jobs, workers, cache)
    rows = []
    for c, (user, kw, _r), (kd, rate, err, kind, bif, ref) in zip(cases, jobs, out):
        r = {k: repr(float(v)) for k, v in kw.items()}
        r.setdefault("human_gain", "0.0")
        r.setdefault("human_delay", "0.0")
        r.update(task="path", user=user, label=c.label or "defaults", kd_simulated="",
                 kd_floquet="", kd_constant_push=kd, rate_lo=rate, error=err,
                 reading=kind, bifurcation=bif or err, orbit_reference=ref)
        rows.append(r)
    return rows


def _fill_table(parser, args, option, path, need, fill):
    """Read the table ``path`` of ``--option``, fill its columns for the rows
    of ``--rows`` by ``fill(text, args, only)`` and write it atomically; the
    summary (with ``csv``, ``rel``, ``max_frames``, ``runtime_s``)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            text = fh.read()
        table = list(csv.DictReader(io.StringIO(text)))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        parser.error(f"--{option}: cannot read {path!r} ({exc})")
    if not table or not need <= set(table[0]):
        parser.error(f"--{option}: {path!r} is not a sine_periodicity.csv (needs rows and "
                     f"the columns {', '.join(sorted(need))})")
    only = None
    if args.rows is not None:
        try:
            only = _parse_rows(args.rows, last=len(table))
        except ValueError as exc:
            parser.error(f"--rows: {args.rows!r} {exc}")
    outputs = out_or_exit(parser, OutputSet, args.out, "sine_periodicity",
                          files=["sine_periodicity.csv"])
    import warnings

    warnings.simplefilter("ignore", RuntimeWarning)
    t0 = time.perf_counter()
    with outputs:
        text, summary = fill(text, args, only)
        outputs.write_text("sine_periodicity.csv", text)
        path = outputs.final("sine_periodicity.csv")
    summary.update(csv=path, rel=args.rel, max_frames=args.max_frames,
                   runtime_s=time.perf_counter() - t0)
    return summary


def _section_main(parser, args):
    """``--section CSV``: the section columns of an existing table."""
    if args.update or args.cases != "csv" or args.match or args.cache or args.cached_only:
        parser.error("--section takes only --rows, --rel, --max-frames, --workers, --out "
                     "and --json")
    if args.no_section:
        parser.error("--section and --no-section exclude each other")
    summary = _fill_table(parser, args, "section", args.section,
                          {"user", "label", "kd_reading", "method", "bifurcation"},
                          _section_fill)
    if args.json:
        print(dumps(summary))
        return 0
    say(f"section criterion: {summary['n_agree_section_2rel']} of {summary['n_section']} "
        f"rows within {2 * args.rel:.2%} ({summary['n_agree_section']} within "
        f"{args.rel:.2%}); {summary['runtime_s']:.0f} s; {summary['csv']}")
    for b in summary["disagree_section_2rel"]:
        say(f"  not agreeing at {2 * args.rel:.2%}: {b}")
    return 0


def _tail_main(parser, args):
    """``--tail CSV``: the tail columns of an existing table."""
    if args.update or args.cases != "csv" or args.match or args.cache or args.cached_only:
        parser.error("--tail takes only --rows, --rel, --max-frames, --workers, "
                     "--lyapunov-cache, --out and --json")
    if args.no_tail:
        parser.error("--tail and --no-tail exclude each other")
    summary = _fill_table(parser, args, "tail", args.tail,
                          {"user", "label", "kd_reading", "method", "bifurcation",
                           "kd_floquet_constant_push"}, _tail_fill)
    if args.json:
        print(dumps(summary))
        return 0
    say(f"tail criterion: {summary['n_agree_tail_2rel']} of {summary['n_tail']} rows within "
        f"{2 * args.rel:.2%} ({summary['n_agree_tail']} within {args.rel:.2%}); at the "
        f"lengthened Lyapunov readings {summary['n_agree_tail_long_2rel']} "
        f"({summary['n_agree_tail_long']}); {summary['section_cells_differing']} section "
        f"cells differ from the table's; {summary['runtime_s']:.0f} s; {summary['csv']}")
    for b in summary["disagree_tail_long_2rel"]:
        say(f"  not agreeing at {2 * args.rel:.2%}: {b}")
    return 0


def _check_cache_path(parser, option, path):
    """Refuse (exit 2, naming ``option``) a JSON-lines cache ``path`` that
    cannot be read and appended to: empty, a folder, in a folder that does
    not exist, or an existing file without read and write access (checked
    before any run, so that no computed reading is lost at the end)."""
    if not path.strip():
        parser.error(f"{option}: {path!r} is empty (a file name is needed)")
    if os.path.isdir(path):
        parser.error(f"{option}: {path!r} is a folder, not a file")
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        parser.error(f"{option}: {path!r}: the folder {folder!r} does not exist")
    if os.path.exists(path) and not os.access(path, os.R_OK | os.W_OK):
        parser.error(f"{option}: {path!r} cannot be read and appended to")


def main(argv=None):
    parser = _parser()
    args = parser.parse_args(argv)
    if not (0 < args.rel <= 0.1):
        parser.error(f"--rel: {args.rel!r} is outside (0, 0.1]")
    if not (100 <= args.max_frames <= 200000):
        parser.error(f"--max-frames: {args.max_frames!r} is outside [100, 200000]")
    if not (1 <= args.workers <= 16):
        parser.error(f"--workers: {args.workers!r} is outside [1, 16]")
    if args.update and not os.path.isfile(args.update):
        parser.error(f"--update: {args.update!r} is not a file")
    for option, path in (("--cache", args.cache), ("--lyapunov-cache", args.lyapunov_cache)):
        if path is not None:
            _check_cache_path(parser, option, path)
    if args.lyapunov_cache is not None and args.tail is None:
        parser.error("--lyapunov-cache is read only with --tail CSV")
    if args.section is not None and args.tail is not None:
        parser.error("--section and --tail exclude each other")
    if args.section is not None:
        return _section_main(parser, args)
    if args.tail is not None:
        return _tail_main(parser, args)
    if args.cases == "full":
        if args.cached_only and not args.cache:
            parser.error("--cached-only needs --cache FILE")
        span = None
        if args.rows is not None:
            try:
                span = _parse_rows(args.rows, last=len(_sine_cases()))
            except ValueError as exc:
                parser.error(f"--rows: {args.rows!r} {exc}")
        rows = _full_rows(args.rel, args.workers, args.match, args.cache,
                          args.cached_only, span)
        if not rows:
            chosen = [f"{k} {v!r}" for k, v in (("--rows", args.rows),
                                                ("--match", args.match)) if v is not None]
            parser.error("no sine case"
                         + (" selected by " + " and ".join(chosen) if chosen else "")
                         + (f" has a reading in --cache {args.cache!r} (--cached-only)"
                            if args.cached_only else ""))
    else:
        if args.rows is not None:
            parser.error("--rows needs --cases full")
        try:
            rows = _rows(args.csv)
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            parser.error(f"--csv: cannot read {args.csv!r} ({exc})")
        rows = [r for r in rows if _matches(r["user"], r["label"], args.match)]
        if not rows:
            parser.error(f"--csv: {args.csv!r} has no validated sine-path rows"
                         + (f" matching {args.match!r}" if args.match else ""))
    outputs = out_or_exit(parser, OutputSet, args.out, "sine_periodicity",
                          files=["sine_periodicity.csv"])
    import warnings

    from analysis.full_model import frozen_push_shift
    from analysis.periodicity import periodicity_bracket
    from analysis.validate import ValidationCase
    from models.users import HumanModel

    warnings.simplefilter("ignore", RuntimeWarning)
    t0 = time.perf_counter()
    keys = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
            "sensor_latency", "human_gain", "human_delay", "error_scale")
    cases, kd_const, rates = [], [], []
    for r in rows:
        kw = {k: float(r[k]) for k in keys}
        user = r["user"]
        if user == "perfect":
            kw.pop("human_gain")
            kw.pop("human_delay")
        cases.append(ValidationCase.make("path", user, label=r["label"], **kw))
        if "kd_constant_push" in r:       # --cases full: computed here
            kd_const.append(r["kd_constant_push"])
            rates.append(r["rate_lo"])
            continue
        if not r["kd_floquet"]:           # the table has none: computed here
            kd, rate, _err, kind, bif, oref = _orbit_job((user, kw, args.rel))
            kd_const.append(kd)
            rates.append(rate)
            r["reading"], r["bifurcation"], r["orbit_reference"] = kind, bif or _err, oref
            continue
        kf = float(r["kd_floquet"])
        shift = 0.0
        if user == "human":
            shift = frozen_push_shift("path", HumanModel(), settle_s=float(r["settle_s"]),
                                      horizon_s=float(r["horizon_s"]), force=kw["force"])
        g = kf / (1 - kf) * math.exp(-shift)
        kc = g / (1 + g)
        kd_const.append(kc)
        # the horizon: the Floquet exponent at the lower run, interpolated in
        # ln g from the table's exponents at the twin search's bracket ends
        try:
            a, b = float(r["kd_bracket_lo"]), float(r["kd_bracket_hi"])
            ra, rb = float(r["rate_floquet_lo_per_s"]), float(r["rate_floquet_hi_per_s"])
            la = math.log(a / (1 - a)) - shift
            lb = math.log(b / (1 - b)) - shift
            x = math.log(kc * (1 - args.rel) / (1 - kc * (1 - args.rel)))
            rates.append(ra + (x - la) * (rb - ra) / (lb - la) if lb != la else None)
        except (ValueError, ZeroDivisionError):
            rates.append(None)
    rates = [None if (x is None or not math.isfinite(x) or x >= 0) else x for x in rates]
    with outputs:
        res = periodicity_bracket(cases, kd_const, rel=args.rel, rate_ref=rates,
                                  max_frames=args.max_frames)
        first = [p is not None and p[0].converges and not p[1].converges for p in res]
        # where the nearest whole frame count's boundary is not bracketed: the
        # boundary interpolated to the unscaled curve (r = 1), bracketed again
        from analysis.orbit_floquet import sine_orbit_boundary_unscaled

        # (an orbit-lost reading is the last orbit found, not a smooth
        # function of the scale: not interpolated)
        # (a reading continued at r = 1 already is: not interpolated again)
        redo = [i for i, ok in enumerate(first)
                if not ok and rows[i].get("reading", "crossing") == "crossing"
                and not rows[i].get("orbit_reference") and math.isfinite(kd_const[i])]
        ref = [rows[i].get("orbit_reference") or "nearest whole frames"
               for i in range(len(rows))]
        kd_ref = list(kd_const)
        for i in redo:
            kw = _orbit_kw(cases[i])
            try:
                kd_ref[i] = sine_orbit_boundary_unscaled(cases[i].user, **kw)[0]
                ref[i] = "interpolated to r = 1"
            except (ArithmeticError, ValueError) as exc:
                ref[i] = f"nearest whole frames (interpolation failed: {exc})"
        if redo:
            again = periodicity_bracket([cases[i] for i in redo], [kd_ref[i] for i in redo],
                                        rel=args.rel, rate_ref=[rates[i] for i in redo],
                                        max_frames=args.max_frames)
            for i, pair in zip(redo, again):
                res[i] = pair
        # the same at twice the half-width: agreement within 2 rel
        wide = periodicity_bracket(cases, kd_ref, rel=2 * args.rel, rate_ref=rates,
                                   max_frames=args.max_frames)
        # +1 crossings: past one a second S-periodic orbit can take over, and
        # a periodicity verdict alone cannot tell it from the primary; the
        # simulator's half period against the primary orbit's own (r = 1),
        # at the same k_d values
        plus = [i for i, r in enumerate(rows)
                if r.get("reading", "crossing") == "crossing"
                and r.get("bifurcation", "").startswith("+1") and res[i] is not None]
        pjobs = []
        for i in plus:
            kw = _orbit_kw(cases[i])
            kds = [res[i][0].k_d, res[i][1].k_d, wide[i][0].k_d, wide[i][1].k_d]
            pjobs.append((cases[i].user, kw, kds))
        if args.workers > 1 and len(pjobs) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=args.workers) as ex:
                pres = list(ex.map(_primary_job, pjobs))
        else:
            pres = [_primary_job(j) for j in pjobs]
        primary = dict(zip(plus, pres))

        # the Lyapunov reading where the orbit reading is "orbit lost" or
        # agrees within 2 rel only by the transition reading
        lyap = {}
        if not args.no_lyapunov:
            lyap = _lyapunov_stage(rows, cases, kd_ref, res, wide, primary, args)

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(_COLUMNS)
        n_agree, n_agree2, bad, bad2, kinds = 0, 0, [], [], {}
        n_trans, n_trans2, bad_t = 0, 0, []
        n_lyap, n_lyap2, n_lyapt2 = 0, 0, 0
        n_read2, n_readt2, bad_read = 0, 0, []
        for i, (r, c, kc, pair) in enumerate(zip(rows, cases, kd_ref, res)):
            reading = r.get("reading", "crossing")
            bif = r.get("bifurcation", "")
            kinds[reading] = kinds.get(reading, 0) + 1
            lr = lyap.get(i)
            if lr is not None and lr.get("agrees_2rel") is not None:
                n_lyap += 1
                n_lyap2 += bool(lr["agrees_2rel"])
                n_lyapt2 += bool(lr["agrees_transition_2rel"])
            if pair is None:
                w.writerow([c.task, c.user, c.label, r["kd_simulated"], r["kd_floquet"],
                            _num(kc), reading, bif, ref[i]] + [""] * 12
                           + ["False", first[i], "", "", "False"] + [""] * 11
                           + ["False", "False"]
                           + _lyap_cells(lyap.get(i), reading, False, False, kc))
                bad_t.append(f"{c.user} {c.label}")
                bad.append(c.label)
                bad2.append(c.label)
                bad_read.append(f"{c.user} {c.label}")
                continue
            lo, hi = pair
            lo2, hi2 = wide[i]
            pf = primary.get(i, [math.nan] * 4)
            on = [_on_primary(run, f) for run, f in zip((lo, hi, lo2, hi2), pf)]
            ok = _verdict(lo, hi, on[0], on[1])
            ok2 = ok or _verdict(lo2, hi2, on[2], on[3])
            okt = _verdict(lo, hi, on[0], on[1], transition=True)
            okt2 = okt or _verdict(lo2, hi2, on[2], on[3], transition=True)
            n_trans += okt
            n_trans2 += okt2
            if not okt2:
                bad_t.append(f"{c.user} {c.label}")
            n_agree += ok
            n_agree2 += ok2
            if not ok:
                bad.append(f"{c.user} {c.label}")
            if not ok2:
                bad2.append(f"{c.user} {c.label}")
            w.writerow([c.task, c.user, c.label, r["kd_simulated"], r["kd_floquet"], _num(kc),
                        reading, bif, ref[i], _num(lo.k_d), _num(hi.k_d), lo.converges,
                        hi.converges,
                        _num(lo.rate), _num(hi.rate), _num(lo.rms_first), _num(lo.rms_last),
                        _num(hi.rms_first), _num(hi.rms_last), _num(lo.half_period_frames),
                        lo.frames, ok, first[i], lo2.converges, hi2.converges, ok2,
                        _num(hi.half_period_frames), _num(pf[0]), _num(pf[1])]
                       + ["" if x is None else x for x in on]
                       + [_num(x.ratio) for x in (lo, hi, lo2, hi2)] + [okt, okt2]
                       + _lyap_cells(lyap.get(i), reading, ok2, okt2, kc))
            use = lr is not None and lr.get("agrees_2rel") is not None
            fin = lr["agrees_2rel"] if use else ok2
            n_read2 += bool(fin)
            n_readt2 += bool(lr["agrees_transition_2rel"] if use else okt2)
            if not fin:
                bad_read.append(f"{c.user} {c.label}")
        text = buf.getvalue()
        mine = {(c.user, c.label) for c in cases}
        if args.update:
            text = _merge(args.update, text)
        ssum = {}
        if not args.no_section:
            table = list(csv.DictReader(io.StringIO(text)))
            only = {n for n, r in enumerate(table, 1) if (r["user"], r["label"]) in mine}
            text, ssum = _section_fill(text, args, only)
        if not args.no_tail:
            table = list(csv.DictReader(io.StringIO(text)))
            only = {n for n, r in enumerate(table, 1) if (r["user"], r["label"]) in mine}
            text, tsum = _tail_fill(text, args, only)
            ssum.update(tsum)
        outputs.write_text("sine_periodicity.csv", text)
        path = outputs.final("sine_periodicity.csv")
    wall = time.perf_counter() - t0
    summary = {"n_cases": len(rows), "n_agree": n_agree, "rel": args.rel,
               "n_agree_2rel": n_agree2, "disagree_2rel": bad2, "readings": kinds,
               "n_agree_transition": n_trans, "n_agree_transition_2rel": n_trans2,
               "disagree_transition_2rel": bad_t,
               "n_agree_nearest_frames": int(sum(first)), "n_interpolated": len(redo),
               "disagree": bad, "csv": path, "runtime_s": wall,
               "n_lyapunov": n_lyap, "n_agree_lyapunov_2rel": n_lyap2,
               "n_agree_reading_2rel": n_read2, "n_agree_reading_transition_2rel": n_readt2,
               "disagree_reading_2rel": bad_read,
               "n_agree_lyapunov_transition_2rel": n_lyapt2, **ssum,
               "lyapunov_rule": ("method column: the Lyapunov reading where the orbit "
                                 "reading is 'orbit lost', was continued at r = 1 between "
                                 "two whole frame counts, or agrees within 2 rel only by "
                                 "the transition reading; not proved (a numerical "
                                 "estimate along the trajectory)"),
               "criterion": ("agrees: the simulator converges to its periodic orbit at "
                             "k_d* (1 - rel) and does not at k_d* (1 + rel) "
                             "(analysis.periodicity); at a +1 crossing 'converges' "
                             "also needs the run's half period within _P_TOL = "
                             f"{_P_TOL:g} of the primary orbit's at the same k_d "
                             "(settles on that orbit, not on one that takes over)")}
    if args.json:
        print(dumps(summary))
        return 0
    say(f"{n_agree} of {len(rows)} sine cases: the simulator settles on its orbit "
        f"{args.rel:.2%} below the Floquet boundary and not {args.rel:.2%} above "
        f"({wall:.0f} s); {path}")
    say(f"{n_agree2} of {len(rows)} within {2 * args.rel:.2%} (the same runs at "
        f"k_d* (1 -/+ {2 * args.rel:g})); readings: "
        + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())))
    for b in bad:
        say(f"  not agreeing at {args.rel:.2%}: {b}")
    for b in bad2:
        say(f"  not agreeing at {2 * args.rel:.2%}: {b}")
    if n_lyap:
        say(f"Lyapunov reading (NOT PROVED: a numerical estimate along the trajectory) "
            f"on {n_lyap} rows (orbit lost or transition-only): {n_lyap2} agree within "
            f"{2 * args.rel:.2%}, {n_lyapt2} by the transition reading; by the method "
            f"column {n_read2} of {len(rows)} agree within {2 * args.rel:.2%}")
    return 0


if __name__ == "__main__":
    exit_main(main)
