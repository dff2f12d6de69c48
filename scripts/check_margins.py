"""Margin gate for CI: fail when a fixture design loses its margins.

Usage::

    python scripts/check_margins.py designs.toml [--json] [--design NAME ...]

Reads the ``[[design]]`` tables and the ``[requirements]`` of a TOML file
(format: :mod:`analysis.gate`), computes every design's margins with
:func:`analysis.margins.margins` and prints a table (design, stable,
margins against requirements, verdict).

Exit status (the gate's contract; :data:`analysis.gate.EXIT_PASS` ...):

- 0: every design was evaluated and passes;
- 1: at least one design was evaluated and fails (and for nothing else);
- 2: invalid input: usage, a missing, unreadable or non-regular file (a FIFO
  is refused, never read), a file over 1 MiB or with more than 256 designs,
  text that is not UTF-8, invalid or too deeply nested TOML, an invalid
  design or requirement (the message names the design and the key);
- 3: internal error (an exception that is not an input error; one line on
  stderr naming it; report it as a bug);
- 130 on Ctrl-C, 143 on SIGTERM, 141 when stdout is closed.

Design names are printed with non-printable characters and backslashes
escaped (``\\n``, ``\\x00``, ``\\\\``), so a name cannot add lines to the
report.  ``--json`` prints one JSON object instead: ``{"passed": bool,
"designs": [{"name", "stable", "spectral_radius", "gain_margin",
"lower_gain_margin", "phase_margin_deg", "delay_margin_s", "requirements",
"failures", "passed", "designed"}, ...]}`` (``designed``: for a design
with a controller range, ``force_filter_hz = [2, 40]``, the setting found
by :func:`analysis.controller_design.recommend_controller`, else null).  As in every script of the project, infinite
or undefined numbers are ``null``: an infinite margin (no crossover) of a
stable design, or any margin of an unstable one; ``failures`` says which
requirement failed and why.
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import argparse
import os
import sys
import warnings

# Dense eigenvalue problems of a few hundred states (the delay-margin walk):
# one BLAS thread, as scripts/gain_map.py; a second one on a loaded 2-core
# machine made designs/paper.toml take 32-50 s instead of 5.5 s (measured,
# load 9).  A user's setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser, add_progress_option, dumps, progress_bar, progress_wanted, designs_or_exit, exit_main)
from analysis.gate import (  # noqa: E402
    EXIT_FAIL,
    EXIT_INTERNAL,
    EXIT_INVALID,
    EXIT_PASS,
    MAX_DESIGNS,
    MAX_FILE_BYTES,
    check_design,
    display_name,
    format_report,
)

PROG = "check_margins.py"

EPILOG = f"""exit status:
  {EXIT_PASS}    every design passes
  {EXIT_FAIL}    a design was evaluated and fails its requirements (only that)
  {EXIT_INVALID}    invalid input: usage; a missing, unreadable or non-regular file
       (FIFOs are refused); over {MAX_FILE_BYTES} bytes or {MAX_DESIGNS} designs;
       not UTF-8; invalid TOML; an invalid design or requirement
  {EXIT_INTERNAL}    internal error (not a verdict; please report it)
  130  interrupted (Ctrl-C); 143 terminated (SIGTERM); 141 stdout closed"""


def _one_line(exc):
    return " ".join(str(exc).split()) or type(exc).__name__


def _run(parser, args):
    designs = designs_or_exit(parser, args.designs, args.design, "--design")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # method notes, not verdicts
        with progress_bar(progress_wanted(args), total=len(designs), desc="designs",
                          unit="design") as bar:
            checks = []
            for d in designs:  # analysis.gate.check_designs, one design at a time
                bar.set_postfix_str(display_name(d.name)[:40], refresh=False)
                try:
                    checks.append(check_design(d))
                except ValueError as exc:  # the library's "invalid input"
                    parser.error(f"{args.designs}: design {display_name(d.name)!r}: "
                                 f"{_one_line(exc)}")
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
             "failures": list(c.failures), "notes": list(c.notes), "passed": c.passed,
             "designed": c.designed} for c in checks]}
        print(dumps(obj))
    else:
        print(format_report(checks))
    return EXIT_PASS if passed else EXIT_FAIL


def main(argv=None):
    parser = Parser(
        prog=PROG,
        description="Check the stability margins of fixture designs in a TOML file.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("designs", help="TOML file with [[design]] tables")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--design", action="append", metavar="NAME",
                        help="check only this design (repeatable; the whole file is "
                             "still validated)")
    add_progress_option(parser)
    args = parser.parse_args(argv)
    try:
        return _run(parser, args)
    except (KeyboardInterrupt, BrokenPipeError):
        raise  # run_main: 130 / 141, one line
    except Exception as exc:  # noqa: BLE001 - the gate's contract: never exit 1
        print(f"{PROG}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              f"(exit {EXIT_INTERNAL}: not a verdict; please report it)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    exit_main(main, PROG)
