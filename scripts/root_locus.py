"""Root locus of the fixture loop in k_d, written as a PNG.

Every option not given takes models.params.paper_design(task, user).
Example::

    python scripts/root_locus.py --task rcm --user perfect --out rl.png
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    build_parser, call_or_exit, design_from_args, dumps, out_or_exit, run_main)
from analysis.io import FIGURE_FORMATS, atomic_savefig, check_output_file  # noqa: E402
from analysis.rootlocus import MAX_POINTS, kd_root_locus, plot_root_locus  # noqa: E402


def main(argv=None):
    parser = build_parser(
        "root_locus.py",
        "Closed-loop poles as k_d runs over [0, 1), with the unit circle and "
        "the exact crossings, written to a PNG.",
        json_help="print one JSON object on stdout: out (the PNG), crossings "
                  "([k_d, [re, im]] pairs), method, n_points")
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
    out = f"root_locus_{task}_{user}.png" if args.out is None else args.out
    out_or_exit(parser, check_output_file, out, "--out", formats=FIGURE_FORMATS)
    rl = call_or_exit(parser, kd_root_locus, task, user, n=args.n, **kw)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 6))
    ax = fig.add_subplot()
    plot_root_locus(rl, ax=ax)
    atomic_savefig(fig, out, dpi=120)
    if args.json:
        print(dumps({"task": task, "user": user, "parameters": kw, "out": out,
                     "method": rl.method, "n_points": int(rl.k_d.size),
                     "crossings": [[k, [z.real, z.imag]] for k, z in rl.crossings]}))
    else:
        print(f"{task}/{user}: {rl.k_d.size} k_d values, {len(rl.crossings)} "
              f"crossing(s) -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main, "root_locus.py"))
