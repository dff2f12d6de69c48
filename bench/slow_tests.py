#!/usr/bin/env python
"""The quick loop's list of long tests, tests/slow_tests.txt, from a measured run.

The full suite (README: ``python -m pytest -n 2``) runs every test; the quick
loop (``python -m pytest -m "not slow" -n 2``) leaves out the tests marked
``slow``.  A test is marked in one of two ways:

* in its source (``@pytest.mark.slow``, ``pytestmark``): the long validation
  runs, the programs in new processes, chosen by hand;
* by its node id in ``tests/slow_tests.txt`` (``tests/conftest.py`` adds the
  mark at collection): every other test whose set-up, call and tear-down took
  at least ``--threshold`` seconds in the run the file names, written by this
  program from that run's ``--durations=0`` report.

So the quick loop is the tests that are each cheap on the measured machine,
and the list says which run it came from.  Regenerate it after changes that
move the durations::

    python -m pytest -n 2 -p no:cacheprovider --durations=0 > durations.txt
    python bench/slow_tests.py durations.txt --threshold 0.2 --write

(the run reads the list as it is: a listed test is still run and measured by
the full suite; the program ignores the list when it asks which tests the
sources mark).
"""

import math
import os
import re
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import Parser, run_main  # noqa: E402
from analysis.io import atomic_write_text  # noqa: E402

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

#: The list file (one node id a line; ``#`` starts a comment line).
LIST_PATH = os.path.join(ROOT, "tests", "slow_tests.txt")

#: The environment variable that makes ``tests/conftest.py`` ignore the list
#: (value ``0``), so a collection sees only the marks of the sources.
ENV_SWITCH = "VFSTAB_TEST_SLOW_LIST"

_LINE = re.compile(r"^\s*([0-9]+(?:\.[0-9]+)?)s (setup|call|teardown)\s+(\S.*?)\s*$")


def read_durations(text):
    """Seconds per test of a pytest ``--durations=0`` report.

    Parameters
    ----------
    text : str
        The report (pytest's standard output; other lines are ignored).

    Returns
    -------
    dict
        Node id -> set-up + call + tear-down seconds (wall) of the lines
        present (pytest hides phases under 0.005 s, which count 0 here).
    """
    out = {}
    for line in text.splitlines():
        m = _LINE.match(line)
        if m:
            out[m.group(3)] = out.get(m.group(3), 0.0) + float(m.group(1))
    return out


def read_list(text):
    """The node ids of a list file's text (comments and blank lines
    skipped), in file order."""
    ids = []
    for line in text.splitlines():
        s = line.strip()
        if s and not s.startswith("#"):
            ids.append(s)
    return ids


def choose(durations, marked, threshold):
    """The node ids to list: at least ``threshold`` seconds and not marked
    ``slow`` in their source, sorted.

    Parameters
    ----------
    durations : dict
        Node id -> seconds (:func:`read_durations`).
    marked : set of str
        Node ids the sources mark ``slow``.
    threshold : float
        Seconds, > 0.
    """
    if not 0 < threshold < math.inf:
        raise ValueError(f"threshold={threshold!r} is outside (0, inf) s")
    return sorted(k for k, v in durations.items() if v >= threshold and k not in marked)


def marked_in_sources():
    """Node ids the sources mark ``slow``: a collection with ``-m slow`` that
    ignores the list (a new process, the repository's pytest configuration)."""
    env = dict(os.environ, **{ENV_SWITCH: "0"})
    p = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", "slow",
                        "-p", "no:cacheprovider"], cwd=ROOT, env=env,
                       capture_output=True, text=True)
    if p.returncode not in (0, 5):  # 5: nothing collected
        raise RuntimeError(f"pytest --collect-only exited {p.returncode}: {p.stderr[-2000:]}")
    return {line.strip() for line in p.stdout.splitlines() if "::" in line}


def list_text(ids, source, threshold):
    """The list file's text: a header naming the run and the rule, then the
    ids."""
    head = [
        "# Tests the quick loop (python -m pytest -m \"not slow\" -n 2) leaves out,",
        "# besides those marked slow in their source; tests/conftest.py marks them.",
        f"# Rule: set-up + call + tear-down >= {threshold:g} s in the run below",
        "# (written by bench/slow_tests.py; regenerate it there).  The full suite",
        "# runs them all.",
        f"# Run: {source}",
    ]
    return "\n".join(head + list(ids)) + "\n"


def main(argv=None):
    p = Parser(prog="slow_tests.py", description=__doc__.splitlines()[0])
    p.add_argument("durations", nargs="+",
                   help="pytest --durations=0 reports: the full suite's, and the quick "
                        "loop's (a test whose set-up another test paid in the full run "
                        "pays it there); a test's seconds are its largest over them")
    p.add_argument("--threshold", type=float, default=0.2,
                   help="seconds a test takes to be listed (default 0.2)")
    p.add_argument("--run", default=None,
                   help="what the report's run was (tree, machine, load), for the list's "
                        "header (default: the report's file name)")
    p.add_argument("--write", action="store_true",
                   help=f"write {os.path.relpath(LIST_PATH, ROOT)} (default: print a summary)")
    a = p.parse_args(argv)
    if not 0 < a.threshold < math.inf:
        p.error(f"--threshold={a.threshold!r} is outside (0, inf) s")
    durations = {}
    for path in a.durations:
        try:
            with open(path) as f:
                got = read_durations(f.read())
        except (OSError, UnicodeDecodeError) as exc:
            p.error(f"durations={path!r} cannot be read: {exc}")
        if not got:
            p.error(f"durations={path!r} has no --durations=0 lines")
        for k, v in got.items():
            durations[k] = max(v, durations.get(k, 0.0))
    marked = marked_in_sources()
    ids = choose(durations, marked, a.threshold)
    listed = set(ids)
    quick = sum(v for k, v in durations.items() if k not in marked and k not in listed)
    print(f"{len(durations)} timed tests ({sum(durations.values()):.1f} s); "
          f"{len(marked)} marked in the sources "
          f"({sum(durations.get(k, 0.0) for k in marked):.1f} s); "
          f"{len(ids)} listed at >= {a.threshold:g} s "
          f"({sum(durations[k] for k in ids):.1f} s); quick loop {quick:.1f} s of tests")
    if a.write:
        if not ids:
            p.error(f"--write: no test took --threshold={a.threshold:g} s or more; an "
                    f"empty list would leave out nothing (the file is kept)")
        atomic_write_text(LIST_PATH, list_text(
            ids, a.run or ", ".join(os.path.basename(d) for d in a.durations), a.threshold),
            option="--write")
        print(f"wrote {LIST_PATH}")
    return 0


if __name__ == "__main__":
    run_main(main)
