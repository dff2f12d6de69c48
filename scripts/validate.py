"""Simulated against exact linear k_d boundaries over a grid of cases.

Runs analysis.validate.validate_boundaries on the full grid (or the coarse
one of the tests) and writes OUT/validation.csv and OUT/validation.png
(simulated against linear boundary, identity line, +/-2 % band).  With
``--model full`` the full simulator (sine path, joint-space cone, the
documented operator) is validated by twin runs instead, into
OUT/validation_full.csv and .png; ``--extras`` adds the operator's extras
one at a time (OUT/validation_extras.csv).  OUT defaults to
``out/paper_figs``, outside the tracked tree; ``--out paper_figs``
regenerates the tracked copy.  ``--replot CSV`` draws the figure of a
table written before (no simulation).  Examples::

    python scripts/validate.py --out paper_figs --json
    python scripts/validate.py --model full --extras --out paper_figs
    python scripts/validate.py --model full --replot paper_figs/validation_full.csv --out paper_figs
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser,
    add_progress_option,
    dumps,
    name_option,
    out_or_exit,
    progress_bar,
    progress_wanted,
    exit_main,
    say,
)
from analysis.io import OutputSet  # noqa: E402
from analysis.validate import (  # noqa: E402
    VALIDATION_TARGET,
    plot_validation,
    read_validation_csv,
    validate_boundaries,
    validation_cases,
    write_validation_csv,
)


def _parser():
    p = Parser(
        prog="validate.py",
        description="Stability boundary in k_d of the nonlinear simulator "
                    "(batched bisection, growth criterion) against the exact "
                    "linear boundary, over a grid of cases of both tasks and users.")
    p.add_argument("--grid", choices=("full", "coarse"), default="full",
                   help="case grid (default full; coarse is the tests' grid)")
    p.add_argument("--out", default=os.path.join("out", "paper_figs"),
                   help="output folder for validation.csv and validation.png "
                        "(default out/paper_figs, outside the tracked tree; --out "
                        "paper_figs regenerates the tracked copy)")
    p.add_argument("--resolution", type=float, default=0.002,
                   help="relative loop-gain offset the horizon resolves, in "
                        "[1e-06, 0.1] (default 0.002)")
    p.add_argument("--points", type=int, default=12,
                   help="gains per case and search round, in [4, 64] (default 12)")
    p.add_argument("--gamma", type=float, default=1.3,
                   help="initial search bracket [g*/gamma, g* gamma], gamma in (1, 4] "
                        "(default 1.3)")
    p.add_argument("--max-samples", type=int, default=40000,
                   help="upper limit of a horizon in samples, in [100, 200000] "
                        "(default 40000)")
    p.add_argument("--model", choices=("canonical", "full"), default="canonical",
                   help="simulator configuration validated: canonical (the linear "
                        "model's assumptions, default) or full (sine path, "
                        "joint-space cone, documented operator; twin runs)")
    p.add_argument("--extras", action="store_true",
                   help="with --model full: also the cooperative defaults with the "
                        "operator's extras one at a time (validation_extras.csv)")
    p.add_argument("--no-floquet", action="store_true",
                   help="with --model full: skip the sine path's Floquet references "
                        "(the simulator's own periodic orbit, a few seconds of CPU a "
                        "case); their CSV columns are then empty")
    p.add_argument("--workers", type=int, default=None,
                   help="processes over which the groups of cases are validated, in "
                        "[1, 64] (default min(2, CPU count)); the result does not "
                        "depend on it")
    p.add_argument("--no-plot", action="store_true", help="skip validation.png")
    p.add_argument("--replot", metavar="CSV", default=None,
                   help="draw OUT/validation.png (validation_full.png with --model full) "
                        "from a table written before, without simulating")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with the summary on stdout "
                        "(max_rel_disagreement, n_cases, excluded, runtime, ...)")
    add_progress_option(p)
    return p


def _draw(res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    plot_validation(res, axes)
    fig.tight_layout()
    return fig


def _replot(parser, args, stem):
    """--replot: the figure of a saved table into --out (no simulation)."""
    import matplotlib.pyplot as plt

    if args.extras or args.no_plot:
        parser.error("--replot: draws the figure only (no --extras, --no-plot)")
    try:
        res = read_validation_csv(args.replot, model=args.model)
    except (OSError, UnicodeDecodeError, ValueError, KeyError) as exc:
        parser.error(f"--replot: {args.replot!r} is not a validation table "
                     f"({type(exc).__name__}: {exc})")
    outputs = out_or_exit(parser, OutputSet, args.out, f"{stem}_replot")
    with outputs:
        fig = _draw(res)
        png = outputs.savefig(f"{stem}.png", fig, dpi=120)
        plt.close(fig)
    if args.json:
        print(dumps(dict(res.summary(), csv=args.replot, png=png)))
    else:
        say(f"wrote {png} from {args.replot} ({len(res.cases)} cases, "
            f"{sum(not c.resolved for c in res.cases)} unresolved)")
    return 0


def main(argv=None):
    parser = _parser()
    args = parser.parse_args(argv)
    opts = dict(resolution=args.resolution, points=args.points, gamma=args.gamma,
                max_samples=args.max_samples,
                workers=min(2, os.cpu_count() or 1) if args.workers is None
                else args.workers)
    if args.extras and args.model != "full":
        parser.error("--extras: needs --model full")
    if args.no_floquet and args.model != "full":
        parser.error("--no-floquet: needs --model full")
    stem = "validation" if args.model == "canonical" else "validation_full"
    if args.replot is not None:
        return _replot(parser, args, stem)
    # validate the options before any work (exit 2 naming the option)
    try:
        validate_boundaries((), **opts)
    except ValueError as exc:
        msg = str(exc)
        key = msg.split("=", 1)[0].strip().replace("_", "-")
        parser.error(f"--{key}: {' '.join(msg.split())}" if key else name_option(msg))
    files = [f"{stem}.csv"] + ([] if args.no_plot else [f"{stem}.png"]) + (
        ["validation_extras.csv"] if args.extras else [])
    # the output folder is checked (and created) before any work; the files
    # are committed together at the end, the set's manifest last
    outputs = out_or_exit(parser, OutputSet, args.out, stem, files=files)
    t0 = time.perf_counter()
    with outputs, progress_bar(progress_wanted(args), desc=f"validate ({args.model})",
                               unit="round") as bar:
        def progress(message):
            bar.set_postfix_str(message, refresh=False)
            bar.update(1)

        floq = {"floquet": False} if args.no_floquet else {}
        res = validate_boundaries(validation_cases(args.grid), progress=progress,
                                  model=args.model, **opts, **floq)
        extras = None
        if args.extras:
            from analysis.full_model import operator_extras_effect, write_extras_csv

            bar.set_postfix_str("operator extras")
            extras = operator_extras_effect(**opts, **floq)
        wall = time.perf_counter() - t0
        write_validation_csv(res, outputs.path(f"{stem}.csv"))
        csv_path = outputs.final(f"{stem}.csv")
        extras_path = None
        if extras is not None:
            write_extras_csv(extras, outputs.path("validation_extras.csv"))
            extras_path = outputs.final("validation_extras.csv")
        png_path = None
        if not args.no_plot:
            import matplotlib.pyplot as plt

            fig = _draw(res)
            png_path = outputs.savefig(f"{stem}.png", fig, dpi=120)
            plt.close(fig)
    summary = res.summary()
    summary.update(grid=args.grid, runtime_s=wall, csv=csv_path, png=png_path)
    if extras is not None:
        summary["extras"] = [r.as_dict() for r in extras]
        summary["extras_csv"] = extras_path
    if args.json:
        print(dumps(summary))
        return 0
    say(f"{args.model} simulator: "
          f"{summary['n_cases']} cases validated ({summary['n_excluded']} excluded), "
          f"{res.n_simulate_calls} batched simulate calls, {wall:.1f} s")
    say(f"max relative disagreement in k_d: {res.max_rel_disagreement:.3e} "
          f"(target {VALIDATION_TARGET:g}); in g = k_d/(1-k_d): "
          f"{res.max_rel_disagreement_g:.3e}")
    for key, d in summary["by_task_user"].items():
        lo, hi = d["kd_linear_range"]
        say(f"  {key:13s} {d['n_cases']:3d} cases, k_d* in [{lo:.4f}, {hi:.4f}], "
              f"max rel. {d['max_rel_disagreement']:.2e} (g: {d['max_rel_disagreement_g']:.2e})")
    for x in summary["over_target"]:
        say(f"  over the target: {x['task']}/{x['user']} {x['label']}: "
              f"{x['rel_disagreement']:.2e} (error frame turns {x['rotation_angle_rad']:.3g} rad; "
              f"{x['rel_disagreement_rotated']:.1e} against the cos-scaled linear boundary)")
    if res.linear_model_rotates:
        say("the linear model includes the cone's rotating error frame "
              "(symbolic.plants); the cos(Delta) diagnosis is skipped")
    else:
        say(f"against the linear boundary with the cone's loop gains scaled by cos(Delta): "
              f"max {res.max_rel_disagreement_rotated:.3e}")
    for x in summary["excluded"]:
        say(f"  excluded {x['task']}/{x['user']} {x['label']}: {x['reason']}")
    if args.model == "full":
        say(f"one-sided: largest k_d by which the simulator goes unstable below the "
              f"linear boundary {summary['max_nonconservative']:.3e}; simulated "
              f"boundary above the linear one in {summary['n_simulated_above_linear']} "
              f"cases; stable over the whole bracket in "
              f"{summary['n_stable_over_bracket']}, unstable over it in "
              f"{summary['n_unstable_over_bracket']}")
    if args.model == "full" and summary["n_floquet"]:
        say(f"sine path against the Floquet analysis (analysis.floquet): "
            f"{summary['n_resolved_by_floquet']} of {summary['n_floquet']} cases resolved "
            f"(Floquet exponents at the bracket ends agree in sign with the simulator); "
            f"|k_sim - k_floquet| / k_floquet max {summary['max_rel_disagreement_floquet']:.3e}, "
            f"{summary['n_floquet_within_1pct']} within 1 %")
    for r in extras or ():
        say(f"  {r.variant:36s} {r.task:4s} k_d* {r.kd_linear:.6f} simulated "
              f"{r.kd_simulated:.6f}  ln(g_sim/g*) {r.shift_g:+.2e}  frozen-push "
              f"prediction {r.frozen_push_prediction:+.2e}  {r.note}")
    say(f"wrote {csv_path}" + (f" and {png_path}" if png_path else "")
          + (f" and {extras_path}" if extras_path else ""))
    return 0


if __name__ == "__main__":
    exit_main(main, "validate.py")
