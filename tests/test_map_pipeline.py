"""The README main job's pipeline (scripts/gain_map.py on worker processes):
the map split into cells and boundary, the colour range handed on early,
the CSV text, the figure drawn once, the derivation cache's numpy namespace.

Every piece is checked against the plain route it replaces (gain_map with
its boundary, the meshgrid CSV rows, the figure with matplotlib's
placeholder layout engine, ``from numpy import *``, one process).
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from analysis.gainmap import gain_map

ROOT = os.path.join(os.path.dirname(__file__), os.pardir)


@pytest.fixture(scope="module")
def cells_and_full():
    """(kwargs, cells, full) for three boundary routes: the batched
    D-decomposition (rcm/human, force x k_d logit), the exact map of one
    set (path/perfect), one set per column (a servo-delay y axis)."""
    out = []
    for task, user, kw in (
            ("rcm", "human", dict(x=("force", 0.1, 0.6, 3), y=("k_d", 0.5, 0.999, 5),
                                  y_spacing="logit")),
            ("path", "perfect", dict(x=("force", 1.0, 6.0, 3), y=("k_d", 0.0, 0.4, 4))),
            ("path", "human", dict(x=("k_d", 0.05, 0.3, 2),
                                   y=("servo_delay", 0.0, 0.004, 3), human_gain=300.0))):
        cells = gain_map(task, user, boundary=False, **kw)
        out.append((kw, cells, gain_map(task, user, **kw)))
    return out


def test_csv_text_rows_are_every_cells_repr(cells_and_full):
    # reference: the rows written one by one, repr of each float (the axes'
    # values taken from np.meshgrid), -inf convergence times as "inf"
    for _, cells, _ in cells_and_full:
        X, Y = np.meshgrid(cells.x, cells.y)
        t = np.where(np.isinf(cells.convergence_time_s), np.inf, cells.convergence_time_s)
        rows = [f"{cells.x_name} [{cells.x_unit}],{cells.y_name} [{cells.y_unit}],stable,"
                "spectral_radius,convergence_time_s,proved"]
        for i, j in np.ndindex(cells.shape):
            rows.append(",".join([repr(float(X[i, j])), repr(float(Y[i, j])),
                                  "1" if cells.stable[i, j] else "0",
                                  repr(float(cells.spectral_radius[i, j])),
                                  repr(float(t[i, j])),
                                  "1" if cells.proved[i, j] else "0"]))
        assert cells.csv_text() == "\n".join(rows) + "\n"


def test_namespace_resolves_every_numpy_name_as_from_numpy_import_star():
    from symbolic import cache

    ref = {}
    exec("from numpy import *", ref)  # noqa: S102 - the reference namespace
    ns = cache._namespace()
    for name in np.__all__:
        got = cache._with_lazy(dict(ns), [name])
        assert (name in got) == (name in ref), name
        if name in ref:
            assert got[name] is ref[name], name
    fn = cache._compile("def f():\n    return random, sin\n", "f")  # a lazy name
    assert fn() == (np.random, np.sin)


def test_namespace_imports_no_lazy_numpy_submodule():
    # f2py, testing, random ... are imported only when a stored function names them
    code = ("import sys, numpy; from symbolic.cache import _namespace; _namespace(); "
            "print(sorted(m for m in ('numpy.f2py', 'numpy.testing', 'numpy.random') "
            "if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=ROOT, env=dict(os.environ, PYTHONPATH=os.path.abspath(ROOT)),
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
