"""Does the simulator settle on its periodic orbit just below the Floquet boundary?

For every sine-path case of a full-simulator validation table
(validation_full.csv, written by ``scripts/validate.py --model full``), runs
the simulator at ``k_d* (1 -/+ rel)`` around the case's Floquet boundary of
the simulator's own orbit (analysis.orbit_floquet; for the operator the
boundary at constant push, i.e. the table's with the push variation's shift
taken out; computed here where the table has none) and decides from the run alone whether it converges to its
periodic orbit (analysis.periodicity).  A case agrees when the lower run
converges and the upper one does not: the simulator's boundary is then
within ``rel`` of the Floquet boundary.  Writes OUT/sine_periodicity.csv.
Example::

    python scripts/sine_periodicity.py --csv paper_figs/validation_full.csv --out paper_figs
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import csv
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
            "converges_lo_2rel", "converges_hi_2rel", "agrees_2rel")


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
    p.add_argument("--max-frames", type=int, default=12000,
                   help="longest run in camera frames, in [100, 200000] (default 12000)")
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
    p.add_argument("--json", action="store_true", help="print one JSON summary")
    add_progress_option(p)
    return p


def _num(x):
    return "" if not (isinstance(x, float) and math.isfinite(x)) else repr(x)


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return [r for r in csv.DictReader(fh)
                if r.get("task") == "path" and r.get("status") == "validated"]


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
        return math.nan, None, str(exc), "none", ""
    kd = b.kd_star
    if b.kind != "crossing":
        # the orbit's window ends with the orbit: its phase multiplier is near
        # 1 there (0.9986 at c_tau 0.6, 4 N, one frame, one tick), the run
        # converges slowly (-0.025 /s measured at 0.5 % below): the longest
        # horizon (a nominal rate that the cap max_frames overrides)
        return kd, -1e-4, "", b.kind, b.bifurcation
    # the exponent at the lower run (its horizon), linear in ln g from the
    # crossing's stable bracket end to 0 at the crossing
    (ka, _kb), (la, _lb) = b.bracket, b.log_rho_bracket
    x, xa, xs = (math.log(k / (1 - k)) for k in (kd * (1 - rel), ka, kd))
    half_period = b.at_star.frames * kw.get("sensor_period", 1 / 30)   # M frames (s)
    rate = None
    if xs > xa and la < 0:
        rate = la * (xs - x) / (xs - xa) / half_period
    return kd, rate, "", b.kind, b.bifurcation


def _matches(user, label, match):
    return match is None or any(m in f"{user} {label}" for m in match)


def _job_key(job):
    user, kw, rel = job
    return dumps({"user": user, "rel": rel, **{k: float(v) for k, v in sorted(kw.items())}})


def _cache_keys(cache):
    import json

    keys = set()
    if cache and os.path.exists(cache):
        with open(cache, encoding="utf-8") as fh:
            for line in fh:
                try:
                    keys.add(json.loads(line)["key"])
                except (ValueError, KeyError, TypeError):
                    continue
    return keys


def _cached_jobs(jobs, workers, cache):
    """:func:`_orbit_job` over ``jobs``; with ``cache`` (a JSON-lines file)
    the results found there are reused and each new one is appended as it
    arrives (a run that is stopped resumes)."""
    import json

    done = {}
    if cache and os.path.exists(cache):
        with open(cache, encoding="utf-8") as fh:
            for line in fh:
                try:
                    d = json.loads(line)
                    done[d["key"]] = tuple(d["result"])
                except (ValueError, KeyError, TypeError):
                    continue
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
        kd, rate, err, kind, bif = done[_job_key(j)]
        out.append((float(kd) if kd is not None else math.nan,
                    None if rate is None else float(rate), err, kind, bif))
    return out


def _full_rows(rel, workers, match=None, cache=None, cached_only=False):
    """Rows for ``--cases full``: every sine case of the full grid with a
    boundary in (0, 1), its constant-push orbit boundary and the Floquet
    exponent at the lower run (the horizon)."""
    from analysis.validate import validation_cases

    cases = [c for c in validation_cases("full") if c.task == "path"
             and dict(c.params).get("c_tau", 0.0) < 1.0
             and _matches(c.user, c.label or "defaults", match)]
    jobs = []
    for c in cases:
        d = c.design()
        kw = {k: d[k] for k in ("c", "c_tau", "force", "servo_period", "servo_delay",
                                "sensor_period", "sensor_latency", "error_scale")}
        if c.user == "human":
            kw.update(human_gain=d["human_gain"], human_delay=d["human_delay"])
        jobs.append((c.user, kw, rel))
    if cached_only:
        have = _cache_keys(cache)
        keep = [i for i, j in enumerate(jobs) if _job_key(j) in have]
        cases, jobs = [cases[i] for i in keep], [jobs[i] for i in keep]
    out = _cached_jobs(jobs, workers, cache)
    rows = []
    for c, (user, kw, _r), (kd, rate, err, kind, bif) in zip(cases, jobs, out):
        r = {k: repr(float(v)) for k, v in kw.items()}
        r.setdefault("human_gain", "0.0")
        r.setdefault("human_delay", "0.0")
        r.update(task="path", user=user, label=c.label or "defaults", kd_simulated="",
                 kd_floquet="", kd_constant_push=kd, rate_lo=rate, error=err,
                 reading=kind, bifurcation=bif or err)
        rows.append(r)
    return rows


def main(argv=None):
    parser = _parser()
    args = parser.parse_args(argv)
    if not (0 < args.rel <= 0.1):
        parser.error(f"--rel: {args.rel!r} is outside (0, 0.1]")
    if not (100 <= args.max_frames <= 200000):
        parser.error(f"--max-frames: {args.max_frames!r} is outside [100, 200000]")
    if not (1 <= args.workers <= 16):
        parser.error(f"--workers: {args.workers!r} is outside [1, 16]")
    if args.cases == "full":
        if args.cached_only and not args.cache:
            parser.error("--cached-only needs --cache FILE")
        rows = _full_rows(args.rel, args.workers, args.match, args.cache,
                          args.cached_only)
        if not rows:
            parser.error(f"--match: no sine case matches {args.match!r}")
    else:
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
            kd, rate, _err, kind, bif = _orbit_job((user, kw, args.rel))
            kd_const.append(kd)
            rates.append(rate)
            r["reading"], r["bifurcation"] = kind, bif or _err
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
        redo = [i for i, ok in enumerate(first)
                if not ok and rows[i].get("reading", "crossing") == "crossing"
                and math.isfinite(kd_const[i])]
        ref = ["nearest whole frames"] * len(rows)
        kd_ref = list(kd_const)
        for i in redo:
            d = cases[i].design()
            kw = {k: d[k] for k in keys if k in d}
            if cases[i].user == "perfect":
                kw.pop("human_gain", None)
                kw.pop("human_delay", None)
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
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(_COLUMNS)
        n_agree, n_agree2, bad, bad2, kinds = 0, 0, [], [], {}
        for i, (r, c, kc, pair) in enumerate(zip(rows, cases, kd_ref, res)):
            reading = r.get("reading", "crossing")
            bif = r.get("bifurcation", "")
            kinds[reading] = kinds.get(reading, 0) + 1
            if pair is None:
                w.writerow([c.task, c.user, c.label, r["kd_simulated"], r["kd_floquet"],
                            _num(kc), reading, bif, ref[i]] + [""] * 12
                           + ["False", first[i], "", "", "False"])
                bad.append(c.label)
                bad2.append(c.label)
                continue
            lo, hi = pair
            ok = lo.converges and not hi.converges
            lo2, hi2 = wide[i]
            ok2 = ok or (lo2.converges and not hi2.converges)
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
                        lo.frames, ok, first[i], lo2.converges, hi2.converges, ok2])
        outputs.write_text("sine_periodicity.csv", buf.getvalue())
        path = outputs.final("sine_periodicity.csv")
    wall = time.perf_counter() - t0
    summary = {"n_cases": len(rows), "n_agree": n_agree, "rel": args.rel,
               "n_agree_2rel": n_agree2, "disagree_2rel": bad2, "readings": kinds,
               "n_agree_nearest_frames": int(sum(first)), "n_interpolated": len(redo),
               "disagree": bad, "csv": path, "runtime_s": wall,
               "criterion": ("agrees: the simulator converges to its periodic orbit at "
                             "k_d* (1 - rel) and does not at k_d* (1 + rel) "
                             "(analysis.periodicity)")}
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
    return 0


if __name__ == "__main__":
    exit_main(main)
