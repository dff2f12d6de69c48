"""Shared test configuration: one BLAS thread, a non-interactive matplotlib
backend, figures closed after every test, ``sys.path`` restored after every
test, the garbage collector kept off the objects of the imports.

The suite's linear algebra is on small matrices, where a second OpenBLAS
thread on a shared 2-core machine only adds contention (a 95 x 95 ``eigvals``
was measured at 100 ms with two threads against 2.3 ms with one); the
variable must be set before numpy loads, and a value set by the user wins.
"""

import gc
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _keep_bytecode():
    """With ``PYTHONDONTWRITEBYTECODE`` set (container images often set it)
    no process of the run keeps the bytecode of the package, the tests and
    the scripts: each of the two workers compiles them again while
    collecting (9.2 s of CPU against 4.1 s with bytecode, measured) and each
    of the ~150 programs the tests start compiles what it imports (0.2-0.3 s
    of a 0.5-0.8 s start).  The run (the workers and the programs they
    start inherit the environment) writes bytecode as Python does by
    default, in the ``__pycache__`` folders git ignores.  (A
    ``PYTHONPYCACHEPREFIX`` folder would also recompile the installed
    packages, whose bytecode is in their own ``__pycache__``: 5 s more per
    worker on a first run.)  ``VFSTAB_TEST_PYCACHE=0`` turns this off."""
    if not os.environ.get("PYTHONDONTWRITEBYTECODE") or \
            os.environ.get("VFSTAB_TEST_PYCACHE") == "0":
        return
    del os.environ["PYTHONDONTWRITEBYTECODE"]
    sys.dont_write_bytecode = False


_keep_bytecode()

# matplotlib's non-interactive backend, read when matplotlib is imported
# (the test processes and the programs they start).  Importing matplotlib
# here (0.3 s with numpy) delayed the start of the workers: the controller
# imports this file before it starts them, and draws nothing.
os.environ["MPLBACKEND"] = "Agg"
if "matplotlib" in sys.modules:  # imported already (a plugin): switch it
    import matplotlib

    matplotlib.use("Agg")

import pytest  # noqa: E402


# --------------------------------------------------------------------------
# the garbage collector: the objects of the imports and the collection
# --------------------------------------------------------------------------
# A worker holds ~1.5 million objects once numpy, scipy, sympy, control,
# cvxpy, matplotlib and the package are imported and the tests collected.
# Python's full (generation 2) collections, triggered as the tests allocate,
# look at every one of them each time, and so do the collections at the
# interpreter's exit (pytest's unconfigure collects five times, the
# finalisation again): 1.3 s from the last line of a process that imported
# those libraries to its exit, against 0.05 s with the objects frozen
# (measured).  gc.freeze() moves the objects that exist now to a generation
# the collector skips; objects the tests create later are collected as
# before (a frozen object is still freed when its reference count drops to
# zero; a cycle of frozen objects stays until the exit, and none is garbage
# when it is frozen: a collection comes just before each freeze).
# VFSTAB_TEST_GC_FREEZE=0 turns it off.
#
# The collection itself (the imports of the libraries and of every module,
# for the tests and the doctests) creates those objects, and the collector's
# full collections while it runs looked at each of them several times: a
# process that collects is run with the collector off until the collection
# ends (its one collection before the freeze finds every cycle left; a
# worker's gc callbacks measured 3-4 full collections of ~150 ms each there,
# and a collection of the whole suite took 2.45-2.96 s of CPU with the
# collector off against 2.71-3.65 s with it on, three alternating pairs).
# An xdist controller, which collects nothing, keeps its collector.
_FREEZE = os.environ.get("VFSTAB_TEST_GC_FREEZE") != "0"
_PAUSED = []


def _pause_gc(config):
    """The collector off in a process that collects (a worker, or a run
    without xdist) until :func:`pytest_collection_finish`."""
    controller = getattr(config.option, "dist", "no") != "no" and \
        not os.environ.get("PYTEST_XDIST_WORKER")
    if _FREEZE and not controller and gc.isenabled():
        gc.disable()
        _PAUSED.append(True)


def _resume_gc():
    if _PAUSED:
        _PAUSED.clear()
        gc.enable()


def pytest_collection_finish(session):
    if _FREEZE:
        gc.collect()
        gc.freeze()
    _resume_gc()


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session):
    _resume_gc()  # a collection that failed before its end
    # what the tests left (caches: sympy's, the derivations'): one
    # collection, then frozen before pytest's and the interpreter's
    if _FREEZE:
        gc.collect()
        gc.freeze()


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:  # no figure can exist before pyplot is imported
        plt.close("all")


@pytest.fixture(autouse=True)
def _restore_sys_path():
    """``sys.path`` as it was before the test.  Each program of ``scripts/``
    puts its repository in front of ``sys.path`` when it is loaded, and the
    tests that load a program afresh for each call (its own module, from
    its file) added one more entry every time: 72 in one worker after six
    test files, hundreds over the suite.  Every import not already in
    ``sys.modules`` (a package's first import, and every failed one: the
    optional solvers a library probes for again and again) looks through
    all of them, about 7 us an entry (measured: 42 us a failed import with
    5 entries, 530 us with 77)."""
    saved = list(sys.path)
    yield
    if sys.path != saved:
        sys.path[:] = saved


@pytest.fixture
def count_calls(monkeypatch):
    """``count_calls(module, name, real=None)`` replaces ``module.name``
    (through ``monkeypatch``) with a wrapper that calls ``real`` (default:
    the attribute being replaced) and appends 1 to the list it returns at
    each call: a test's check of which loop or fallback ran."""
    def install(module, name, real=None):
        calls = []
        target = getattr(module, name) if real is None else real

        def spy(*a, **k):
            calls.append(1)
            return target(*a, **k)

        monkeypatch.setattr(module, name, spy)
        return calls
    return install


@pytest.fixture
def assert_same_run():
    """``assert_same_run(fast, ref)``: two :class:`models.simulate.SimulationResult`
    bitwise equal (its arrays, metrics and tick count): a fast loop against
    the generic loop it stands in for."""
    import numpy as np

    def check(fast, ref):
        for attr in ("time", "states", "tool", "forces", "errors", "diverged",
                     "divergence_time", "along"):
            np.testing.assert_array_equal(getattr(fast, attr), getattr(ref, attr),
                                          err_msg=attr)
        assert fast.metrics.keys() == ref.metrics.keys()
        for key in ref.metrics:
            np.testing.assert_array_equal(fast.metrics[key], ref.metrics[key], err_msg=key)
        assert fast.options["n_ticks"] == ref.options["n_ticks"]
    return check


# --------------------------------------------------------------------------
# scheduling on several workers (pytest-xdist, ``-n 2``: the README's command)
# --------------------------------------------------------------------------
# xdist's default ("load") sends each worker runs of consecutive tests, so a
# module-scoped fixture is built once on each worker that gets one of its
# tests, and the long validation tests, spread over the collection, can end
# up one after another on one worker while the other is idle.  With
# "loadgroup" (chosen below unless --dist is given) xdist hands out one test
# (or one group) at a time; the tests of a module that use one of its
# module- or class-scoped fixtures form one group, run on one worker, so the
# fixture is built once; and the tests marked slow (the long ones) are
# handed out first, so the short ones fill in at the end (greedy list
# scheduling: the end of the run is off the optimum by one short test).
# Without xdist (or with -n 0) none of this applies.
def _dist_given(config):
    """The --dist of the command line or addopts ("no" when not given)."""
    return getattr(config.known_args_namespace, "dist", "no")


def pytest_configure(config):
    _pause_gc(config)
    # the controller: -n N alone has become --dist load by now
    if getattr(config.option, "dist", "no") == "load" and _dist_given(config) == "no":
        config.option.dist = "loadgroup"
    if getattr(config.option, "dist", "no") != "no" and \
            not os.environ.get("PYTEST_XDIST_WORKER"):
        _rewrite_ahead(config)


# --------------------------------------------------------------------------
# the test modules' rewritten bytecode, once for all workers
# --------------------------------------------------------------------------
# pytest compiles each test module with its asserts rewritten and keeps the
# result in __pycache__ (``*-pytest-*.pyc``); a fresh checkout has none, and
# the workers, collecting at the same time, each rewrote all 97 test files:
# 3 s of CPU per worker before its first test (measured on a fresh clone:
# a run that collects and deselects everything, 6.6 s of CPU with the files
# rewritten against 12.7 s without).  The controller rewrites them in a
# thread while the workers start (pytest's own functions: the same code
# objects, written atomically as pytest writes them; a worker that gets to
# a file first rewrites it itself, as before).  Nothing happens when the
# files are current, without xdist, with ``--assert=plain`` or when Python
# writes no bytecode; any failure leaves it to the workers.
_AHEAD = []


def _rewrite_ahead(config):
    if sys.dont_write_bytecode or getattr(config.option, "assertmode", "") != "rewrite":
        return
    try:
        import threading
        from pathlib import Path

        from _pytest.assertion.rewrite import (PYC_TAIL, _read_pyc, _rewrite_test,
                                               _write_pyc, assertstate_key, get_cache_dir,
                                               try_makedirs)
        state = config.stash[assertstate_key]
    except Exception:  # noqa: BLE001 - another pytest: the workers rewrite
        return
    files = sorted(Path(__file__).resolve().parent.glob("test_*.py"))
    # only the files the run collects (a run of one file rewrites one)
    given = [Path(config.invocation_params.dir, a.split("::")[0]).resolve()
             for a in config.args]
    files = [f for f in files if not given
             or any(f == g or g in f.parents for g in given)]

    def run():
        for fn in files:
            try:
                folder = get_cache_dir(fn)
                if not try_makedirs(folder):
                    return
                pyc = folder / (fn.name[:-3] + PYC_TAIL)
                if _read_pyc(fn, pyc) is None:
                    source_hash, co = _rewrite_test(fn, config)
                    _write_pyc(state, co, source_hash, pyc)
            except Exception:  # noqa: BLE001 - that file is left to the workers
                continue

    t = threading.Thread(target=run, name="vfstab-rewrite-ahead", daemon=True)
    t.start()
    _AHEAD.append(t)


def pytest_unconfigure(config):
    for t in _AHEAD:  # long done: no temporary pyc left behind by an exit
        t.join()


def _loadgroup_worker(config):
    """True in a worker of a loadgroup run (chosen above or given)."""
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return False
    if _dist_given(config) == "no":
        # the workers parse the command line again, where --dist is absent:
        # tell xdist to send the group names (read at collection finish)
        config.option.loadgroup = True
    return bool(getattr(config.option, "loadgroup", False))


_SHARED_SCOPES = ("module", "class", "package")


def _shared_fixture(item):
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    for name in item.fixturenames:
        defs = info.name2fixturedefs.get(name)
        if defs and defs[-1].scope in _SHARED_SCOPES:
            return True
    return False


# The tests that run the sympy derivations of the paper's loops (linearise,
# rotating_frame, controller_dynamics: 4-6 s of CPU in a new process, kept
# in memory by functools.lru_cache) form one group too.  Spread over both
# workers, each worker derived all of them (measured: both derived the four
# task/user pairs of linearise and rotating_frame in a quick loop; the
# second worker's first-derivation tests took 5.5 s of CPU at load 6).
# The files whose tests (or doctests) call them (test_fixture_derive: its
# references are the paper's linearise and numeric_rotation_factor; the
# file took 9.4 s of CPU in one full run and 6.2 s in another, by where its
# tests ran: the two cone tests 2.25 + 1.77 s on the other worker, 0.17 +
# 0.43 s on the group's; test_map_verdicts: its unit-root test's reference is
# the path's linearise, 0.49 s of sympy on the other worker in a full run;
# test_symbolic_paper: symbolic.paper's four derivations, cached per process,
# which symbolic/DERIVATION.md's generation and the module's doctests make too):
_DERIVATION_FILES = frozenset(
    f"tests/{name}.py" for name in (
        "test_cache", "test_controller_dynamics", "test_fixture_derive", "test_map_verdicts",
        "test_plants", "test_plants_multirate", "test_shipped", "test_symbolic_linearisation",
        "test_symbolic_paper", "test_symbolic_report", "test_symbolic_rotating_frame"))
_DERIVATION_GROUP = "sympy-derivations"


def _group(item):
    """The item's xdist group (None: handed out alone)."""
    path = item.nodeid.split("::")[0]
    if path in _DERIVATION_FILES or path.startswith("symbolic/"):
        return _DERIVATION_GROUP
    if _shared_fixture(item):
        return path
    return None


# --------------------------------------------------------------------------
# the quick loop: tests/slow_tests.txt
# --------------------------------------------------------------------------
# Besides the tests their sources mark slow, the tests listed in
# tests/slow_tests.txt (node ids; written by bench/slow_tests.py from a
# measured full run: each took at least its threshold) get the mark at
# collection, so ``-m "not slow"`` (the quick loop) leaves them out and the
# full suite runs them as before.  VFSTAB_TEST_SLOW_LIST=0 ignores the list.
_SLOW_LIST = os.path.join(os.path.dirname(os.path.abspath(__file__)), "slow_tests.txt")


def _listed_slow():
    """The node ids of tests/slow_tests.txt (empty when it is missing or
    turned off)."""
    if os.environ.get("VFSTAB_TEST_SLOW_LIST") == "0" or not os.path.exists(_SLOW_LIST):
        return frozenset()
    with open(_SLOW_LIST) as f:
        return frozenset(s for s in (line.strip() for line in f)
                         if s and not s.startswith("#"))


@pytest.hookimpl(tryfirst=True)  # before the mark plugin's -m deselection
def pytest_collection_modifyitems(config, items):
    listed = _listed_slow()
    if listed:
        for item in items:
            if item.nodeid in listed and item.get_closest_marker("slow") is None:
                item.add_marker(pytest.mark.slow)
    if not _loadgroup_worker(config):
        return
    groups = {}
    for item in items:
        group = groups[item] = _group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
    # the slow tests first, then the derivations' group (one worker's long
    # unit of work: handed out early), then the rest
    items.sort(key=lambda item: (item.get_closest_marker("slow") is None,
                                 groups[item] != _DERIVATION_GROUP))
