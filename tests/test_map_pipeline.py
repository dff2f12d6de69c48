"""The README main job's pipeline (scripts/gain_map.py on worker processes):
the map split into cells and boundary, the colour range handed on early,
the CSV text, the figure drawn once, the derivation cache's numpy namespace.

Every piece is checked against the plain route it replaces (gain_map with
its boundary, the meshgrid CSV rows, the figure with matplotlib's
placeholder layout engine, ``from numpy import *``, one process).
"""

import math
import os
import subprocess
import sys
import types

import numpy as np
import pytest

from analysis import mapfiles
from analysis.gainmap import gain_map
from analysis.map_boundary import boundary_of

from _programs import program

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


def test_boundary_of_gives_gain_maps_boundary(cells_and_full):
    # reference: gain_map with boundary=True (the one-call route)
    for kw, cells, full in cells_and_full:
        assert cells.boundary == () and cells.boundary_method == "not computed"
        m = mapfiles.with_boundary(cells, **kw)
        assert m.boundary == full.boundary and len(full.boundary) == full.x.size
        # from the small stand-in a worker gets (task, user, axes, radii)
        view = mapfiles.boundary_view(cells)
        assert mapfiles.map_boundary(view, **kw) == (full.boundary, full.boundary_method,
                                                     full.boundary_closed)
        assert m.boundary_method == full.boundary_method
        assert m.boundary_closed == full.boundary_closed
        assert m.boundary_dict() == full.boundary_dict()
        assert m.csv_text() == full.csv_text()


def test_boundary_of_refuses_a_box_map(cells_and_full):
    _, cells, _ = cells_and_full[0]
    with pytest.raises(ValueError, match="box map"):
        boundary_of(cells, arm_mass=(0.5, 1.0))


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


def _reference_range(maps):
    # the range over every map's cells at once (the concatenated cells)
    vals = np.concatenate([m.convergence_time_s[m.stable & np.isfinite(m.convergence_time_s)
                                                & (m.convergence_time_s > 0)].ravel()
                           for m in maps])
    if vals.size == 0 or not vals.min() < vals.max():
        return None
    return float(vals.min()), float(vals.max())


def test_time_ranges_combine_to_the_range_of_all_cells():
    rng = np.random.default_rng(12)
    special = np.array([0.0, -1.0, np.inf, -np.inf, np.nan, 1e-300, 1e300])
    for _ in range(300):
        maps = []
        for _ in range(int(rng.integers(1, 5))):
            t = rng.lognormal(0.0, 3.0, size=(3, 4))
            mask = rng.random(t.shape) < 0.3
            t[mask] = rng.choice(special, size=int(mask.sum()))
            stable = rng.random(t.shape) < rng.choice([0.0, 0.2, 1.0])
            if rng.random() < 0.2:
                t[:] = 2.5  # one value only: no range
            maps.append(types.SimpleNamespace(convergence_time_s=t, stable=stable))
        ref = _reference_range(maps)
        got = mapfiles.combine_time_ranges([mapfiles.time_range_of(m) for m in maps])
        assert got == ref
        assert mapfiles.shared_time_range(maps) == ref


def test_png_is_drawn_once_and_pixels_are_the_placeholder_engines(tmp_path, monkeypatch,
                                                                  cells_and_full):
    # reference: the same figure with matplotlib's placeholder layout engine
    # left in place (savefig's extra disabled draw)
    from matplotlib.figure import Figure

    _, _, full = cells_and_full[0]
    draws = []
    real = Figure.draw
    monkeypatch.setattr(Figure, "draw", lambda self, r: (draws.append(1), real(self, r)))
    mapfiles.write_gain_map_png(full, tmp_path, "new", t_range=(0.01, 10.0))
    assert len(draws) == 1
    monkeypatch.setattr(mapfiles, "_no_layout_engine", lambda fig: None)
    mapfiles.write_gain_map_png(full, tmp_path, "old", t_range=(0.01, 10.0))
    assert len(draws) == 3
    assert (tmp_path / "new.png").read_bytes() == (tmp_path / "old.png").read_bytes()
    from PIL import Image

    with Image.open(tmp_path / "new.png") as im:  # 6.4 x 5.4 in at 120 dpi
        assert im.size == (768, 648)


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


def test_slots_hand_values_from_a_worker():
    from analysis._cli import fill_slot, read_slots, shared_slots, worker_pool

    slots = shared_slots(3, 2)
    assert read_slots(slots) == [False, False, False]
    with worker_pool(1, slots=slots) as pool:
        pool.submit(fill_slot, 0, tuple, (1.5, -math.inf)).result()
        pool.submit(fill_slot, 2, type(None)).result()
        with pytest.raises(ValueError, match="3 values for a slot of 2"):
            pool.submit(fill_slot, 1, tuple, (1.0, 2.0, 3.0)).result()
    assert read_slots(slots) == [(1.5, -math.inf), False, None]
    with pytest.raises(RuntimeError, match="not in a worker_pool"):
        fill_slot(1, tuple, (1.0, 2.0))


@pytest.mark.slow
def test_pool_run_writes_the_files_of_a_one_process_run(tmp_path, capsys):
    # reference: --workers 1 (every map, table and figure in this process)
    script = program("gain_map.py")
    argv = ["--task", "rcm", "--n", "5", "--no-progress"]
    for workers, sub in (("1", "a"), ("2", "b")):
        assert script.main(argv + ["--workers", workers, "--out", str(tmp_path / sub)]) == 0
    capsys.readouterr()
    names = sorted(os.listdir(tmp_path / "a"))
    assert names == sorted(os.listdir(tmp_path / "b")) and len(names) == 7
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), \
            name


class FigureFailed(Exception):
    pass


def _failing_png(result, directory, stem=None, **kwargs):
    # module level: the pool's workers (forked) find it by reference
    if stem.endswith("rcm_human"):
        raise FigureFailed(stem)
    return mapfiles.write_gain_map_png(result, directory, stem, **kwargs)


@pytest.mark.slow
def test_pool_run_figure_error_reaches_the_caller_and_writes_nothing(tmp_path,
                                                                     monkeypatch):
    # the slowest map's figure (rcm/human) fails, wherever it is drawn (this
    # process's figure thread or a worker): the error comes out of main and
    # the output set is discarded (no file, no staging folder left)
    script = program("gain_map.py")
    monkeypatch.setattr(script, "write_gain_map_png", _failing_png)
    out = tmp_path / "o"
    with pytest.raises(FigureFailed, match="gain_map_rcm_human"):
        script.main(["--task", "rcm", "--n", "4", "--no-progress", "--workers", "2",
                     "--out", str(out)])
    assert not out.exists()
