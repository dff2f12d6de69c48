"""Root locus of the fixture loop in k_d, written as a PNG.

Every option not given takes models.params.paper_design(task, user).
Example::

    python scripts/root_locus.py --task rcm --user perfect --out rl.png

With a range LO:HI of the operator (``--arm-mass 0.5:1.5``, ``--arm-damping``,
``--arm-stiffness``, ``--human-gain``, ``--human-delay``) the figure holds the
loci of the box's vertices (the two ends of a delay range) and of the
operators that set the ends of the k_d set stable for every operator in the
box (analysis.rootlocus.box_root_locus), with that set, certified or not, in
the title, the printout and the JSON.  The poles of the whole box fill a
region that these curves do not bound; what the family shows is where the
worst operator's poles leave the unit disc.
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    build_parser, call_or_exit, design_from_args, dumps, out_or_exit, exit_main, task_json,
    task_text, task_units_line)
from analysis.io import FIGURE_FORMATS, atomic_savefig, check_output_file  # noqa: E402
from analysis.rootlocus import (  # noqa: E402
    MAX_POINTS, box_root_locus, kd_root_locus, plot_box_root_locus, plot_root_locus)


def main(argv=None):
    parser = build_parser(
        "root_locus.py",
        "Closed-loop poles as k_d runs over [0, 1), with the unit circle and "
        "the exact crossings, written to a PNG.",
        ranges=True,
        json_help="print one JSON object on stdout: out (the PNG), crossings "
                  "([k_d, [re, im]] pairs), method, n_points; with ranges: loci "
                  "(role, operator, crossings of each), stable_set (intervals, "
                  "certified, worst), certified, note")
    parser.add_argument("--out", default=None,
                        help="figure path, format from the suffix "
                             f"({', '.join(FIGURE_FORMATS)}; default "
                             "root_locus_<task>_<user>.png)")
    parser.add_argument("--n", type=int, default=400,
                        help="points of the uniform part of the k_d grid, in "
                             f"[2, {MAX_POINTS}] (default 400)")
    args = parser.parse_args(argv)
    if not 2 <= args.n <= MAX_POINTS:
        parser.error(f"--n: n={args.n} is outside [2, {MAX_POINTS}] "
                     f"(analysis.rootlocus.MAX_POINTS)")
    task, user, kw = design_from_args(parser, args, k_d=False)
    stem = task_text(task).replace(" ", "_")
    out = f"root_locus_{stem}_{user}.png" if args.out is None else args.out
    out_or_exit(parser, check_output_file, out, "--out", formats=FIGURE_FORMATS)
    from matplotlib.figure import Figure

    if any(isinstance(v, tuple) for v in kw.values()):  # an operator box
        res = call_or_exit(parser, box_root_locus, task, user, n=args.n, **kw)
        fig = Figure(figsize=(7, 8.2))
        ax = fig.add_subplot()
        plot_box_root_locus(res, ax=ax)
        fig.subplots_adjust(bottom=0.25)
        atomic_savefig(fig, out, dpi=120, bbox_inches="tight")
        params = {k: list(v) if isinstance(v, tuple) else v for k, v in kw.items()}
        if args.json:
            print(dumps({"task": task, "user": user, "parameters": params, "out": out,
                         **res.to_dict()}))
        else:
            how = "certified" if res.certified else "NOT certified"
            print(f"{task}/{user}: {len(res.loci)} loci ({how}) -> {out}")
            for role, op, rl in res.loci:
                ops = ", ".join(f"{k}={v:g}" for k, v in op.items())
                cross = ", ".join(f"{k:.6g}" for k, _ in rl.crossings) or "none"
                print(f"  {role:<22} {ops}: crossings at k_d {cross}")
            print(f"  {res.note}")
        return 0
    rl = call_or_exit(parser, kd_root_locus, task, user, n=args.n, **kw)

    fig = Figure(figsize=(6, 6))
    ax = fig.add_subplot()
    plot_root_locus(rl, ax=ax)
    atomic_savefig(fig, out, dpi=120)
    if args.json:
        print(dumps({"task": task_json(task), "user": user, "parameters": kw, "out": out,
                     "method": rl.method, "n_points": int(rl.k_d.size),
                     "crossings": [[k, [z.real, z.imag]] for k, z in rl.crossings]}))
    else:
        print(f"{task_text(task)}/{user}: {rl.k_d.size} k_d values, {len(rl.crossings)} "
              f"crossing(s) -> {out}")
        if task_units_line(task):
            print(task_units_line(task))
    return 0


if __name__ == "__main__":
    exit_main(main, "root_locus.py")
