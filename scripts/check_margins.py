"""Margin gate for CI: fail when a fixture design loses its margins.

Usage::

    python scripts/check_margins.py designs.toml [--json] [--design NAME ...]

Reads the ``[[design]]`` tables and the ``[requirements]`` of a TOML file
(format: :mod:`analysis.gate`), computes every design's margins with
:func:`analysis.margins.margins` and prints a table (design, stable,
margins against requirements, verdict).  Exit status: 0 when every design
passes, 1 when any fails, 2 when the file is missing or invalid (the
message names the design and the key).  ``--json`` prints one JSON object
instead: ``{"passed": bool, "designs": [{"name", "stable",
"spectral_radius", "gain_margin", "lower_gain_margin", "phase_margin_deg",
"delay_margin_s", "requirements", "failures", "passed"}, ...]}``.  As in every script of
the project, infinite or undefined numbers are ``null``: an infinite
margin (no crossover) of a stable design, or any margin of an unstable one;
``failures`` says which requirement failed and why.
"""

from __future__ import annotations

import os
import sys
import warnings

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser, add_progress_option, dumps, progress_bar, progress_wanted, run_main)
from analysis.gate import DesignFileError, check_design, format_report, load_designs  # noqa: E402


def main(argv=None):
    parser = Parser(
        prog="check_margins.py",
        description="Check the stability margins of fixture designs in a TOML file.")
    parser.add_argument("designs", help="TOML file with [[design]] tables")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--design", action="append", metavar="NAME",
                        help="check only this design (repeatable; the whole file is "
                             "still validated)")
    add_progress_option(parser)
    args = parser.parse_args(argv)
    try:
        dfile = load_designs(args.designs)
    except DesignFileError as exc:
        parser.error(str(exc))
    designs = dfile.designs
    if args.design:
        names = [d.name for d in designs]
        for name in args.design:
            if name not in names:
                parser.error(f"--design: {name!r} is not a design of {args.designs} "
                             f"(designs: {', '.join(map(repr, names))})")
        designs = [d for d in designs if d.name in args.design]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # method notes, not verdicts
        with progress_bar(progress_wanted(args), total=len(designs), desc="designs",
                          unit="design") as bar:
            checks = []
            for d in designs:  # analysis.gate.check_designs, one design at a time
                bar.set_postfix_str(d.name[:40], refresh=False)
                checks.append(check_design(d))
                bar.update(1)
    passed = all(c.passed for c in checks)
    if args.json:
        obj = {"passed": passed, "designs": [
            {"name": c.name, "stable": c.stable, "spectral_radius": c.spectral_radius,
             "gain_margin": c.gain_margin,
             "lower_gain_margin": c.lower_gain_margin,
             "phase_margin_deg": c.phase_margin_deg,
             "delay_margin_s": c.delay_margin_s,
             "requirements": c.requirements.as_dict(),
             "failures": list(c.failures), "passed": c.passed} for c in checks]}
        print(dumps(obj))
    else:
        print(format_report(checks))
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(run_main(main, "check_margins.py"))
