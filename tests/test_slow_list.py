"""The quick loop's list of long tests: ``bench/slow_tests.py`` (the
program that writes ``tests/slow_tests.txt`` from a measured run) and
``tests/conftest.py`` (which marks the listed tests ``slow``).

References: hand-written ``--durations`` reports with their sums worked out
by hand; the repository's files themselves (every listed id names a file and
a test in it); pytest's own collection (``--collect-only``) of a file with
and without the list."""

import ast
import os
import subprocess
import sys

import pytest

from bench import slow_tests

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

REPORT = """\
============================= slowest durations ==============================
1.50s call     tests/test_a.py::test_one[x-0.5]
0.25s setup    tests/test_a.py::test_one[x-0.5]
0.20s call     tests/test_b.py::test_two[canonical (sees the true error)]
0.01s teardown tests/test_b.py::test_two[canonical (sees the true error)]
0.19s call     analysis/x.py::analysis.x.func
(5777 durations < 0.005s hidden.  Use -vv to show these durations.)
12 passed in 3.00s
"""


def test_report_phases_are_summed_per_test():
    got = slow_tests.read_durations(REPORT)
    assert set(got) == {"tests/test_a.py::test_one[x-0.5]",
                        "tests/test_b.py::test_two[canonical (sees the true error)]",
                        "analysis/x.py::analysis.x.func"}
    assert got["tests/test_a.py::test_one[x-0.5]"] == pytest.approx(1.75, abs=1e-12)
    assert got["tests/test_b.py::test_two[canonical (sees the true error)]"] == \
        pytest.approx(0.21, abs=1e-12)
    assert slow_tests.read_durations("no durations here\n") == {}


def test_choice_is_inclusive_leaves_the_marked_and_refuses_bad_thresholds():
    d = slow_tests.read_durations(REPORT)
    assert slow_tests.choose(d, set(), 0.21) == [
        "tests/test_a.py::test_one[x-0.5]",
        "tests/test_b.py::test_two[canonical (sees the true error)]"]
    assert slow_tests.choose(d, {"tests/test_a.py::test_one[x-0.5]"}, 0.1) == [
        "analysis/x.py::analysis.x.func",
        "tests/test_b.py::test_two[canonical (sees the true error)]"]
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"threshold=.* is outside \(0, inf\) s"):
            slow_tests.choose(d, set(), bad)


def test_list_text_reads_back():
    ids = ["tests/test_a.py::test_one[x-0.5]", "analysis/x.py::analysis.x.func"]
    text = slow_tests.list_text(ids, "a run", 0.2)
    assert text.startswith("#") and "0.2 s" in text and "Run: a run" in text
    assert slow_tests.read_list(text) == ids
    assert slow_tests.read_list("\n  # c\n\n a::b \n") == ["a::b"]


def _defined_names(path):
    """Top-level and class-level function names of a test file."""
    tree = ast.parse(open(path).read())
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            names.update(f"{node.name}::{n.name}" for n in node.body
                         if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)))
    return names


def test_every_listed_id_names_a_file_and_a_test_in_it():
    with open(os.path.join(ROOT, "tests", "slow_tests.txt")) as f:
        text = f.read()
    assert "Rule:" in text and "Run:" in text  # the header says where the list came from
    ids = slow_tests.read_list(text)
    assert ids, "the list is empty"
    assert len(ids) == len(set(ids)), "an id is listed twice"
    assert ids == sorted(ids)
    names = {}
    for nodeid in ids:
        path, _, rest = nodeid.partition("::")
        full = os.path.join(ROOT, path)
        assert os.path.isfile(full), f"{nodeid}: no file {path}"
        if path.startswith("tests/"):
            if path not in names:
                names[path] = _defined_names(full)
            assert rest.split("[")[0] in names[path], f"{nodeid}: no such test in {path}"
        else:  # a doctest: module.qualname of that file
            module = path[:-3].replace("/", ".").removesuffix(".__init__")
            assert rest == module or rest.startswith(module + "."), nodeid


def _collected(path, *extra, env=None):
    p = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q",
                        "-p", "no:cacheprovider", "-p", "no:xdist", *extra, path],
                       cwd=ROOT, capture_output=True, text=True,
                       env=dict(os.environ, **(env or {})))
    assert p.returncode in (0, 5), p.stdout[-2000:] + p.stderr[-2000:]
    return {line.strip() for line in p.stdout.splitlines() if "::" in line}


@pytest.mark.slow  # two pytest processes
def test_conftest_marks_the_listed_tests_slow():
    path = "tests/test_paper_readings.py"
    with open(os.path.join(ROOT, "tests", "slow_tests.txt")) as f:
        listed = {i for i in slow_tests.read_list(f.read()) if i.startswith(path + "::")}
    assert listed, f"choose a file with a listed test: none of {path} is listed"
    everything = _collected(path, env={"VFSTAB_TEST_SLOW_LIST": "0"})
    assert listed <= everything  # the ids are pytest's own
    quick = _collected(path, "-m", "not slow")
    unlisted_quick = _collected(path, "-m", "not slow", env={"VFSTAB_TEST_SLOW_LIST": "0"})
    assert not (quick & listed)
    assert listed <= unlisted_quick  # without the list they are quick
    assert quick == unlisted_quick - listed
