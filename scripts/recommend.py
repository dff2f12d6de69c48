"""Design k_d, and the controller's own settings, for one operator or a box.

Every option not given takes models.params.paper_design(task, user).
Examples::

    # fastest k_d meeting the margins (analysis.recommend_kd)
    python scripts/recommend.py --task path --user human
    # ... for every operator of an arm box (analysis.boxdesign)
    python scripts/recommend.py --task path --user human --arm-mass 0.5:3
    # the controller setting of least transparency cost that makes the
    # box stable with the margins (analysis.controller_design)
    python scripts/recommend.py --task rcm --user human --lever-arm 0.1 \\
        --arm-mass 0.5:3 --arm-damping 2:50 --arm-stiffness 100:1000 \\
        --force-filter-hz 1:40
    # every element given as a range, compared; the trade-off figure
    python scripts/recommend.py --task path --user human --arm-mass 0.5:3 \\
        --force-filter-hz 1:40 --virtual-mass 0.1:10 --out out/tradeoff
    # the designs of a TOML file (analysis.gate format; ranges allowed)
    python scripts/recommend.py --design designs.toml

A controller option given as a range LO:HI (--force-filter-hz,
--virtual-mass, --velocity-bandwidth-hz) is a design variable: the cheapest
setting in it (transparency cost: the force factor |Y0|/|Y| at
--operator-frequency-hz or the worst over --operator-band-hz) whose k_d
design meets every requirement.  Several ranges are scanned one at a time
(analysis.tradeoff.controller_tradeoff) and the cheapest is reported.  An
operator option given as a range (--arm-mass, --arm-damping,
--arm-stiffness, --human-gain, --human-delay) makes everything hold for
every operator in the box: stability and gain margins from the robust k_d
sets (certified or NOT certified, as the sets are), phase and delay margins
the worst over the box's sampled operators (NOT proved).  The first line
is PROVED, NOT proved or NO DESIGN.

Exit status
-----------
0  a design meeting the requirements was found (PROVED or NOT proved);
1  no design was found (NO DESIGN), or with --require-proved one that is
   not proved;
2  invalid options or design file (one line on stderr naming it).
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import os
import sys
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser, add_design_arguments, call_or_exit, design_from_args, dumps, option_for,
    range_or_float, exit_main, task_json)
from analysis.io import OutputSet  # noqa: E402

PROG = "recommend.py"
_CONTROLLER = ("force_filter_hz", "virtual_mass", "velocity_bandwidth_hz")
_RANGES = ("arm_mass", "arm_damping", "arm_stiffness", "human_gain", "human_delay") \
    + _CONTROLLER

_EPILOG = """exit status: 0 a design meeting the requirements was found (PROVED or
NOT proved: read the first line); 1 no design (NO DESIGN), or with
--require-proved one not proved; 2 invalid options or design file."""


def _pair(text):
    v = range_or_float(text)
    return v if isinstance(v, tuple) else (v, v)


def _build():
    parser = Parser(prog=PROG, description=__doc__.split("\n\n")[0], epilog=_EPILOG)
    parser.add_argument("--design", metavar="FILE", default=None,
                        help="a TOML design file (analysis.gate format; controller and "
                             "operator keys may be [lo, hi] ranges): design each of its "
                             "designs (or those of --name) with its requirements; the "
                             "model options are then not allowed")
    parser.add_argument("--name", action="append", default=None, metavar="NAME",
                        help="with --design: only this design (repeatable)")
    # the design options, --task/--user optional when --design is given
    add_design_arguments(parser, k_d=True, ranges=_RANGES)
    for a in parser._actions:
        if a.dest in ("task", "user"):
            a.required = False
        if a.dest == "k_d":
            a.help = ("with a controller range: hold k_d at this value (the paper's "
                      "0.08) and find the cheapest setting whose margins at it meet the "
                      "requirements; without: not allowed (k_d is designed)")
    g = parser.add_argument_group("requirements and search")
    g.add_argument("--min-gain-margin", type=float, default=2.0,
                   help="required factor >= 1 on the fixture loop gain, both ways "
                        "(default 2)")
    g.add_argument("--min-phase-margin-deg", type=float, default=45.0,
                   help="required phase margin (deg, default 45; <0 for none)")
    g.add_argument("--min-delay-margin-s", type=float, default=None,
                   help="required delay margin (s; default none)")
    g.add_argument("--force-range", type=_pair, default=None, metavar="LO:HI",
                   help="design forces (N or N m; default 0.5-2 x the paper force)")
    g.add_argument("--n-forces", type=int, default=3,
                   help="grid forces, ends included (default 3)")
    g.add_argument("--n-values", type=int, default=7,
                   help="grid values of each controller range (default 7)")
    g.add_argument("--operator-frequency-hz", type=float, default=2.0,
                   help="frequency of the transparency cost (Hz, default 2)")
    g.add_argument("--operator-band-hz", type=_pair, default=None, metavar="LO:HI",
                   help="a band instead: the worst cost over it (Hz)")
    g.add_argument("--boundary-rtol", type=float, default=1e-4,
                   help="relative accuracy of a controller range's located boundary "
                        "(default 1e-4)")
    g.add_argument("--n-refine", type=int, default=3,
                   help="bisection steps with the full design towards the least cost "
                        "(default 3)")
    g.add_argument("--k-ref", type=float, default=0.08,
                   help="reference k_d of the trade-off's gain-margin curve "
                        "(default 0.08, the paper's)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="write the trade-off (recommend_<task>_<user>.png, .csv, "
                             ".json and the set's manifest recommend_<task>_<user>"
                             ".manifest.json; with --design, recommend.manifest.json) "
                             "when a controller range is given")
    parser.add_argument("--replot", metavar="JSON", default=None,
                        help="redraw the trade-off figure of a saved --json output of "
                             "this program, or of the JSON --out wrote, into --out (no "
                             "computation)")
    parser.add_argument("--require-proved", action="store_true",
                        help="exit 1 when the design is not proved for every operator")
    return parser


def _requirements(args):
    pm = args.min_phase_margin_deg
    return dict(min_gain_margin=args.min_gain_margin,
                min_phase_margin_deg=None if pm is None or pm < 0 else pm,
                min_delay_margin_s=args.min_delay_margin_s)


def _design_one(parser, task, user, kw, args, req, search):
    """``(result, kind)``: a ControllerTradeoff ("tradeoff") or a KdDesign
    ("kd")."""
    req = dict(req)
    if "force_range" in req:  # a TOML design's own forces
        search = dict(search, force_range=req.pop("force_range"))
    ctrl = {k: kw.pop(k) for k in _CONTROLLER if isinstance(kw.get(k), tuple)}
    kw.pop("k_d", None)
    given = kw.pop("k_d_given", None)
    if given is not None:
        kw["k_d"] = given
    kw.pop("force", None)  # the design's forces are --force-range
    if ctrl:
        for k, (lo, hi) in ctrl.items():
            if not 0.0 < lo < hi:
                parser.error(f"{option_for(k)}: {k}=({lo:g}, {hi:g}) must satisfy "
                             f"0 < lo < hi")
        from analysis.tradeoff import controller_tradeoff

        t = call_or_exit(parser, controller_tradeoff, task, user, elements=ctrl,
                         k_ref=args.k_ref, boundary_rtol=args.boundary_rtol,
                         n_refine=args.n_refine, **search, **req, **kw)
        return t, "tradeoff"
    from analysis.design import recommend_kd

    d = call_or_exit(parser, recommend_kd, task, user,
                     force_range=search.get("force_range"),
                     n_forces=max(2, search["n_forces"]), **req, **kw)
    return d, "kd"


def _verdict(result, kind):
    """``(word, found, proved)``."""
    if kind == "tradeoff":
        if result.best is None:
            return "NO DESIGN", False, False
        b = result.designs[result.best]
        return b.verdict(), True, bool(b.proved)
    if result.k_d is None or not result.feasible:
        return "NO DESIGN", False, False
    proved = bool(result.proved)
    return ("PROVED" if proved else "NOT proved"), True, proved


def _printout(result, kind):
    if kind == "tradeoff":
        return result.describe()
    if hasattr(result, "describe"):
        return result.describe()
    if result.k_d is None:
        return f"NO DESIGN: {result.reason}"
    word = "PROVED" if result.proved else "NOT proved"
    return (f"{word}: k_d = {result.k_d:.10g} (one operator; requirements checked at "
            f"the {len(result.forces)} grid forces), limited by {result.binding}\n"
            f"  {result.proof}\n"
            f"  gain margin {result.gain_margin:.6g}, phase margin "
            f"{result.phase_margin_deg:.4g} deg, delay margin {result.delay_margin_s:.4g} s, "
            f"spectral radius {result.spectral_radius:.6g}, error settling (1 %) "
            f"{result.settling_time_s:.4g} s")


def _to_dict(result, kind):
    if kind == "tradeoff" or hasattr(result, "box"):
        return result.to_dict()
    keys = ("k_d", "feasible", "reason", "binding", "spectral_radius",
            "convergence_time_s", "settling_time_s", "objective", "gain_margin", "lower_gain_margin", "phase_margin_deg",
            "delay_margin_s", "force_range", "forces", "requirements", "proved", "proof")
    return {k: getattr(result, k) for k in keys}


def _write_out(outset, items):
    """Stage and commit the trade-off files of ``items`` ``[(stem, result)]``."""
    import matplotlib.pyplot as plt

    from analysis.tradeoff import plot_controller_tradeoff

    with outset as out:
        for stem, result in items:
            fig = plot_controller_tradeoff(result)
            out.savefig(f"{stem}.png", fig, dpi=110)
            plt.close(fig)
            out.write_text(f"{stem}.csv", result.csv_text())
            out.write_text(f"{stem}.json", dumps(result.to_dict()) + "\n")


def _replot(parser, args):
    """--replot: the figure of a saved JSON (a tradeoff result) into --out."""
    import json

    import matplotlib.pyplot as plt

    from analysis._cli import out_or_exit
    from analysis.tradeoff import plot_controller_tradeoff

    if args.out is None:
        parser.error("--replot: give --out DIR for the figure")
    try:
        with open(args.replot, encoding="utf-8") as fh:
            obj = json.load(fh)
        t = obj["result"] if "result" in obj else obj  # the --json output or --out's JSON
        t["designs"], t["rows"]  # noqa: B018 - a tradeoff result
    except (OSError, ValueError, KeyError, TypeError) as exc:
        parser.error(f"--replot: {args.replot!r} is not a saved recommend.py --json "
                     f"output with a controller range ({type(exc).__name__}: {exc})")
    stem = f"recommend_{t['task']}_{t['user']}"
    outset = out_or_exit(parser, OutputSet, args.out, f"{stem}_replot")
    with outset as out:
        fig = plot_controller_tradeoff(t)
        out.savefig(f"{stem}.png", fig, dpi=110)
        plt.close(fig)
    return 0


def main(argv=None):
    parser = _build()
    args = parser.parse_args(argv)
    if args.replot is not None:
        return _replot(parser, args)
    req = _requirements(args)
    search = dict(n_forces=args.n_forces, n_values=args.n_values,
                  operator_frequency_hz=args.operator_frequency_hz,
                  operator_band_hz=args.operator_band_hz)
    if args.force_range is not None:
        search["force_range"] = args.force_range
    jobs = []  # (name, task, user, keywords, requirements)
    if args.design is not None:
        from analysis._cli import designs_or_exit, model_keywords

        given = [k for k in model_keywords(args)] + [k for k in ("task", "user")
                                                    if getattr(args, k)]
        if given:
            parser.error(f"{option_for(given[0]) or given[0]}: not allowed with --design "
                         f"(the file gives the design)")
        designs = designs_or_exit(parser, args.design, args.name, "--name")
        for d in designs:
            p = dict(d.params)
            r = d.requirements
            dreq = dict(min_gain_margin=1.0 if r.min_gain_margin is None
                        else r.min_gain_margin,
                        min_phase_margin_deg=r.min_phase_margin_deg,
                        min_delay_margin_s=r.min_delay_margin_s)
            jobs.append((d.name, p.pop("task"), p.pop("user"), p, dreq))
            if args.force_range is None:  # the design's forces: 0.5-2 x its force
                dreq["force_range"] = (0.5 * p["force"], 2.0 * p["force"])
    else:
        for k in ("task", "user"):
            if getattr(args, k) is None:
                parser.error(f"--{k} is required (or --design FILE)")
        if args.force is not None:
            parser.error("--force: a design is for a range of forces: give "
                         "--force-range LO:HI (default 0.5-2 x the paper force)")
        given_kd = args.k_d
        if given_kd is not None and not any(isinstance(getattr(args, k), tuple)
                                            for k in _CONTROLLER):
            parser.error("--k-d: k_d is designed here; --k-d holds it only with a "
                         "controller range (scripts/margins.py checks one design)")
        # the controller ranges are design variables: checked at both ends
        ctrl = {k: getattr(args, k) for k in _CONTROLLER
                if isinstance(getattr(args, k), tuple)}
        for k in ctrl:
            setattr(args, k, None)
        task, user, kw = design_from_args(parser, args, k_d=False)
        import symbolic

        for k, (lo, hi) in ctrl.items():
            if not 0.0 < lo < hi:
                parser.error(f"{option_for(k)}: {k}=({lo:g}, {hi:g}) must satisfy "
                             f"0 < lo < hi")
            for v in (lo, hi):
                try:
                    symbolic.plant_arrays(task, user, **{
                        **{a: (b[0] if isinstance(b, tuple) else b) for a, b in kw.items()},
                        "k_d": 0.0, k: v})
                except ValueError as exc:
                    parser.error(f"{option_for(k)}: {' '.join(str(exc).split())}")
        kw.update(ctrl)
        if given_kd is not None:
            kw["k_d_given"] = given_kd
        jobs.append((None, task, user, kw, req))
    if args.out is not None and not any(
            isinstance(kw.get(k), tuple) for _, _, _, kw, _ in jobs for k in _CONTROLLER):
        parser.error("--out: the trade-off needs a controller range "
                     "(--force-filter-hz, --virtual-mass or --velocity-bandwidth-hz LO:HI)")
    outset = None
    if args.out is not None:  # checked before any work
        from analysis._cli import out_or_exit

        one = jobs[0] if len(jobs) == 1 else None  # one design: its own set name
        name = "recommend" if one is None else (
            f"recommend_{one[1] if isinstance(one[1], str) else one[1].name}_{one[2]}")
        outset = out_or_exit(parser, OutputSet, args.out, name)
    status, outs, files = 0, [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the results' own flags say it
        for name, task, user, kw, rq in jobs:
            result, kind = _design_one(parser, task, user, dict(kw), args, rq, search)
            word, found, proved = _verdict(result, kind)
            if not found or (args.require_proved and not proved):
                status = 1
            if word != "PROVED":
                print(f"{PROG}: {word}" + (f": design {name!r}" if name else "")
                      + f": {task if isinstance(task, str) else task.name}/{user}",
                      file=sys.stderr)
            if outset is not None and kind == "tradeoff":
                stem = f"recommend_{task if isinstance(task, str) else task.name}_{user}"
                files.append((stem if name is None else f"{stem}_{len(files) + 1}", result))
            outs.append((name, task, user, kw, result, kind, word))
    if outset is not None:
        _write_out(outset, files)
    if args.json:
        objs = [{"name": n, "task": task_json(t), "user": u, "verdict": w,
                 "parameters": {k: list(v) if isinstance(v, tuple) else v
                                for k, v in kw.items()},
                 "result": _to_dict(r, kind)} for n, t, u, kw, r, kind, w in outs]
        print(dumps(objs[0] if args.design is None else {"designs": objs}))
        return status
    for n, t, u, kw, r, kind, w in outs:
        if n is not None:
            print(f"== design {n!r}")
        print(_printout(r, kind))
    return status


if __name__ == "__main__":
    exit_main(main, PROG)
