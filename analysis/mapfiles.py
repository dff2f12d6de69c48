"""Files of a gain map: figure, cells, boundary (:func:`save_gain_map`).

Split from :mod:`analysis.gainmap` (which re-exports every name here): the
map is computed there, drawn by :func:`analysis.plotting.plot_gain_map`,
written here.  :func:`write_gain_map_tables` (CSV and boundary JSON) and
:func:`write_gain_map_png` (the figure) are the two halves of
:func:`save_gain_map`, so that a worker process can write a map's tables as
soon as it is computed and its figure once the colour range shared by the
maps of a run (:func:`shared_time_range`) is known (``scripts/gain_map.py``);
:func:`map_with_tables` (``on_cells=``) hands a map's cells on before its
boundary is computed (:func:`with_boundary`), and :func:`map_cells_with_csv`
and :func:`map_boundary` (of a :func:`boundary_view`) are its halves as tasks
of their own, so that every map's colour range (:func:`time_range_of`) is
known while a slow boundary is still to come.
PNGs are written with zlib level 1 (``pil_kwargs={"compress_level": 1}``):
about 20 % larger files, cheaper to encode; the pixels are the same.
"""

from __future__ import annotations

import os
import time

import numpy as np

from .io import atomic_savefig, atomic_write_text, dumps

__all__ = ["shared_time_range", "time_range_of", "combine_time_ranges", "save_gain_map",
           "write_gain_map_tables", "write_gain_map_csv", "write_gain_map_boundary_json",
           "write_gain_map_png", "warm_up_figures", "gain_map_paths", "make_gain_map_files", "map_with_tables",
           "map_cells_with_csv", "map_boundary", "boundary_view", "with_boundary",
           "read_gain_map"]

#: Options of the PNG writer: zlib level 1 (the pixels do not depend on it).
PNG_OPTIONS = {"pil_kwargs": {"compress_level": 1}}


def gain_map_paths(result, directory, stem=None):
    """Paths ``png``, ``csv``, ``json`` of a map's files in ``directory``
    (default stem ``gain_map_<task>_<user>``, ``gain_map_fixture_<name>_<user>``)."""
    directory = os.fspath(directory)
    task = result.task
    stem = stem or (f"gain_map_{task}_{result.user}" if isinstance(task, str)
                    else f"gain_map_fixture_{task.name}_{result.user}")
    return {
        "png": os.path.join(directory, f"{stem}.png"),
        "csv": os.path.join(directory, f"{stem}.csv"),
        "json": os.path.join(directory, f"{stem}_boundary.json"),
    }


def write_gain_map_tables(result, directory, stem=None):
    """Write ``<stem>.csv`` and ``<stem>_boundary.json`` atomically (the
    half of :func:`save_gain_map` that needs no colour range); returns the
    paths of all three files (see :func:`gain_map_paths`)."""
    write_gain_map_csv(result, directory, stem)
    write_gain_map_boundary_json(result, directory, stem)
    return gain_map_paths(result, directory, stem)


def write_gain_map_csv(result, directory, stem=None):
    """Write ``<stem>.csv`` atomically (the cells: it needs no boundary);
    returns its path."""
    path = gain_map_paths(result, directory, stem)["csv"]
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    atomic_write_text(path, result.csv_text())
    return path


def write_gain_map_boundary_json(result, directory, stem=None):
    """Write ``<stem>_boundary.json`` atomically; returns its path."""
    path = gain_map_paths(result, directory, stem)["json"]
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    atomic_write_text(path, dumps(result.boundary_dict(), indent=1) + "\n")
    return path


def write_gain_map_png(result, directory, stem=None, *, dpi=120, t_range=None):
    """Write ``<stem>.png`` atomically (the other half of
    :func:`save_gain_map`); returns its path.

    The figure is matplotlib's :class:`~matplotlib.figure.Figure` on an Agg
    canvas, not a pyplot figure: no figure manager of the user's backend
    (a GUI backend's window) is made, so that any thread may draw it
    (``scripts/gain_map.py`` draws in a thread of its own).  It is made at
    the file's ``dpi``, so that ``tight_layout`` measures the text with the
    renderer ``savefig`` then draws with (its text and mathtext caches
    hit; 9-30 % of a map figure's CPU): the layout is that of the pixels
    written (at matplotlib's default 100 dpi it was laid out for 100 and
    drawn at 120; the README job's figures moved by a few pixels).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .plotting import plot_gain_map

    path = gain_map_paths(result, directory, stem)["png"]
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig = Figure(figsize=(6.4, 5.4), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    plot_gain_map(result, ax=ax, t_range=t_range)
    fig.tight_layout()
    _no_layout_engine(fig)
    atomic_savefig(fig, path, dpi=dpi, **PNG_OPTIONS)
    return path


def warm_up_figures():
    """matplotlib's one-time set-up of the text a map figure draws, now: the
    mathtext parser (its grammar) and the fonts, ~0.1 s that the first
    figure of a process pays otherwise.  Draws nothing.  A program that
    forks workers to draw calls it first, so that they inherit it
    (``scripts/gain_map.py``: 0.12-0.14 s off a worker's first figure)."""
    from matplotlib.backends.backend_agg import RendererAgg
    from matplotlib.font_manager import FontProperties

    renderer = RendererAgg(8, 8, 100)
    for text, ismath in (("$t_{100}$ (s) 0.1", True), ("force F (N m) 0.1", False)):
        renderer.get_text_width_height_descent(text, FontProperties(), ismath=ismath)


def _no_layout_engine(fig):
    """Leave ``fig`` without a layout engine after ``fig.tight_layout()``.

    ``tight_layout`` leaves a placeholder engine, and ``savefig`` makes a
    whole draw with rendering disabled before the real one for any figure
    that has an engine (for the engine's layout: the placeholder's does
    nothing); without it the file is drawn once.  The pixels are the same
    (the README job's four PNGs byte-identical); 11-16 % of a map figure's
    CPU.  Only with matplotlib's default rcParams (``figure.autolayout``
    and ``figure.constrained_layout.use`` off): otherwise ``None`` would
    install an engine of its own, and the figure is left as it is.
    """
    import matplotlib as mpl
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    if (isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine)
            and not mpl.rcParams["figure.autolayout"]
            and not mpl.rcParams["figure.constrained_layout.use"]):
        fig.set_layout_engine(None)


def shared_time_range(maps):
    """One colour range ``(lo, hi)`` (s) of the convergence time for several maps.

    The smallest and largest finite convergence time of the stable cells of
    all ``maps`` (:class:`GainMap`); ``None`` when there is none (or only
    one value).  The same as :func:`combine_time_ranges` of each map's
    :func:`time_range_of`.
    """
    return combine_time_ranges([time_range_of(m) for m in maps])


def time_range_of(result):
    """``(lo, hi)``: the smallest and largest finite, positive convergence
    time (s) of one map's stable cells; ``None`` when there is none."""
    t = result.convergence_time_s
    vals = t[result.stable & np.isfinite(t) & (t > 0)]
    if vals.size == 0:
        return None
    return float(vals.min()), float(vals.max())


def combine_time_ranges(ranges):
    """The colour range of :func:`shared_time_range` from the maps'
    :func:`time_range_of` (``None`` entries: maps without a stable cell);
    min and max are exact, so this is the range of all the maps' cells."""
    ranges = [r for r in ranges if r is not None]
    if not ranges:
        return None
    lo, hi = min(r[0] for r in ranges), max(r[1] for r in ranges)
    return (float(lo), float(hi)) if lo < hi else None


def save_gain_map(result, directory, stem=None, *, dpi=120, t_range=None):
    """Write ``<stem>.png``, ``<stem>.csv`` and ``<stem>_boundary.json``.

    Each file is written atomically (:func:`analysis.io.atomic_write`:
    a temporary file in ``directory`` renamed into place, mode
    ``0o666 & ~umask``), so a reader never sees a partial file; the three
    files as one set are :class:`analysis.io.OutputSet`'s job
    (``scripts/gain_map.py``).  Infinite piece ends are written as JSON
    ``null``.

    Parameters
    ----------
    result : GainMap
    directory : str or os.PathLike
        Created if missing.
    stem : str, optional
        Default ``gain_map_<task>_<user>``.
    dpi : int, optional
    t_range : (float, float), optional
        Colour range of the convergence time (s), to share one scale
        between maps (:func:`shared_time_range`); default the map's own.

    Returns
    -------
    dict
        Paths written, keys ``png``, ``csv``, ``json``.
    """
    paths = write_gain_map_tables(result, directory, stem)
    write_gain_map_png(result, directory, stem, dpi=dpi, t_range=t_range)
    return paths


def make_gain_map_files(task, user, *, x, y, out, method="auto", progress=None,
                        **fixed):
    """Compute one map and write its files: the unit of work of a process.

    :func:`gain_map` then :func:`save_gain_map`; what comes back is small
    and picklable, so that several maps can run on a
    :class:`concurrent.futures.ProcessPoolExecutor` (``scripts/gain_map.py``
    with ``--workers``).

    Returns
    -------
    summary : dict
        ``shape`` (ny, nx), ``stable_fraction``, ``not_proved`` (cells
        whose verdict is not proved, :attr:`GainMap.proved`), ``boundary``
        (:meth:`GainMap.boundary_dict`), ``paper_point_warning``
        (:meth:`GainMap.paper_point_warning`: None, or a line on an unstable
        or off-map design point).
    paths : dict
        The files written (see :func:`save_gain_map`).
    seconds : float
        Wall time of the computation and the writing (s).
    """
    from .gainmap import gain_map

    t0 = time.perf_counter()
    m = gain_map(task, user, x=x, y=y, method=method, progress=progress, **fixed)
    paths = save_gain_map(m, out)
    summary = dict(shape=m.shape, stable_fraction=float(m.stable.mean()),
                   not_proved=m.n_not_proved, boundary=m.boundary_dict(),
                   paper_point_warning=m.paper_point_warning())
    return summary, paths, time.perf_counter() - t0


def map_with_tables(task, user, *, directory, stem, progress=None, on_cells=None,
                    **kwargs):
    """:func:`analysis.gainmap.gain_map`, then its CSV and boundary JSON
    (:func:`write_gain_map_tables`): a worker's unit of work in
    ``scripts/gain_map.py`` (the figure waits for the run's shared colour
    range).  Returns the :class:`analysis.gainmap.GainMap`.

    ``on_cells``, a callable, is called with the map's cells (the map
    without its boundary; with it for a box map, :mod:`analysis.boxmap`)
    as soon as they and the CSV are written, before the boundary is
    computed (:func:`with_boundary`): the figures' colour range can then be
    known while a slow boundary is still to come.  The map returned and
    the files are the same either way.
    """
    from .gainmap import gain_map

    box = any(isinstance(v, (tuple, list)) for k, v in kwargs.items()
              if k not in _MAP_OPTIONS)
    if on_cells is None or box:
        m = gain_map(task, user, progress=progress, **kwargs)
        write_gain_map_tables(m, directory, stem)
        if on_cells is not None:
            on_cells(m)
        return m
    cells = gain_map(task, user, progress=progress, boundary=False, **kwargs)
    write_gain_map_csv(cells, directory, stem)
    on_cells(cells)
    m = with_boundary(cells, **kwargs)
    write_gain_map_boundary_json(m, directory, stem)
    return m


#: Keywords of :func:`analysis.gainmap.gain_map` that are not the map's
#: fixed model keywords.
_MAP_OPTIONS = ("x", "y", "method", "chunk_cells", "progress", "boundary", "y_spacing")


def with_boundary(cells, boundary=None, **kwargs):
    """``cells`` (:func:`analysis.gainmap.gain_map` with ``boundary=False``
    and ``kwargs``) with its exact boundary: the map ``gain_map`` returns
    with ``boundary=True``.  ``boundary``: the three fields as
    :func:`map_boundary` returned them (computed here when omitted)."""
    import dataclasses

    if boundary is None:
        boundary = map_boundary(cells, **kwargs)
    bnd, method, closed = boundary
    return dataclasses.replace(cells, boundary=bnd, boundary_method=method,
                               boundary_closed=closed)


def boundary_view(cells):
    """What :func:`map_boundary` reads of a map (task, user, the axes' names
    and values, the cells' spectral radii): a small picklable stand-in for
    it, for a task in another process (a quarter of the map's bytes)."""
    import types

    return types.SimpleNamespace(
        task=cells.task, user=cells.user, x_name=cells.x_name, y_name=cells.y_name,
        x=np.asarray(cells.x), y=np.asarray(cells.y),
        spectral_radius=np.asarray(cells.spectral_radius))


def map_boundary(cells, *, progress=None, **kwargs):
    """The exact boundary of ``cells`` (a map of :func:`analysis.gainmap.gain_map`
    with ``boundary=False`` and ``kwargs``, or its :func:`boundary_view`):
    ``(boundary, boundary_method, boundary_closed)``, as
    :func:`analysis.map_boundary.boundary_of` returns them (``progress`` is
    not used: a boundary reports none)."""
    from .map_boundary import boundary_of

    return boundary_of(cells, **{k: v for k, v in kwargs.items() if k not in _MAP_OPTIONS})


def map_cells_with_csv(task, user, *, directory, stem, progress=None, **kwargs):
    """The first half of :func:`map_with_tables` as a task of its own: the
    map's cells (:func:`analysis.gainmap.gain_map` with ``boundary=False``)
    and its CSV; returns the map without its boundary (for :func:`map_boundary`
    and :func:`with_boundary`)."""
    from .gainmap import gain_map

    cells = gain_map(task, user, progress=progress, boundary=False, **kwargs)
    write_gain_map_csv(cells, directory, stem)
    return cells


def read_gain_map(csv_path, json_path=None):
    """A :class:`analysis.gainmap.GainMap` from its saved CSV and boundary JSON.

    The inverse of :func:`write_gain_map_tables`: ``csv_text()`` and
    ``boundary_dict()`` of the result give back the files' contents (the
    floats are written with ``repr``).  A CSV without the ``proved`` column
    (written before it existed) reads as nothing proved.  ``step_s`` is not
    in the files (nan).

    Parameters
    ----------
    csv_path : str or os.PathLike
        ``<stem>.csv``.
    json_path : str or os.PathLike, optional
        Default ``<stem>_boundary.json`` beside it.

    Raises
    ------
    ValueError
        A file that is not a gain map's, naming it and what is wrong.
    """
    import csv
    import json
    import math
    from types import MappingProxyType

    from .map_result import GainMap, _readonly

    csv_path = os.fspath(csv_path)
    if json_path is None:
        if not csv_path.endswith(".csv"):
            raise ValueError(f"csv_path={csv_path!r} does not end in .csv; give json_path")
        json_path = csv_path[:-4] + "_boundary.json"
    json_path = os.fspath(json_path)
    with open(csv_path, encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    head = rows[0] if rows else []
    cols = ["stable", "spectral_radius", "convergence_time_s"]
    if len(head) not in (5, 6) or head[2:5] != cols or (len(head) == 6
                                                        and head[5] != "proved"):
        raise ValueError(f"{csv_path!r} is not a gain map's CSV (header {head!r}; expected "
                         f"x, y, {', '.join(cols)}[, proved])")
    try:
        with open(json_path, encoding="utf-8") as fh:
            js = json.load(fh)
        body = np.array([[float(v) for v in r] for r in rows[1:]], dtype=float)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{csv_path!r} / {json_path!r}: not a gain map's files ({exc})") \
            from exc
    if body.ndim != 2 or body.shape[0] == 0 or body.shape[1] != len(head):
        raise ValueError(f"{csv_path!r}: rows of {len(head)} numbers expected")
    nx = int(np.argmax(body[1:, 1] != body[0, 1])) + 1 if np.any(body[:, 1] != body[0, 1]) \
        else body.shape[0]
    if body.shape[0] % nx:
        raise ValueError(f"{csv_path!r}: {body.shape[0]} rows are not whole rows of {nx} "
                         f"x values")
    ny = body.shape[0] // nx
    grid = body.reshape(ny, nx, len(head))
    xs, ys = grid[0, :, 0], grid[:, 0, 1]
    if not (np.all(grid[:, :, 0] == xs) and np.all(grid[:, :, 1] == ys[:, None])):
        raise ValueError(f"{csv_path!r}: the x, y columns are not a grid")
    names = [h.split(" [", 1)[0] for h in head[:2]]
    if [js.get("x_name"), js.get("y_name")] != names:
        raise ValueError(f"{json_path!r} is for {js.get('x_name')!r} x {js.get('y_name')!r}, "
                         f"the CSV for {names[0]!r} x {names[1]!r}")
    task = js["task"]
    if isinstance(task, str) and task.startswith("fixture "):
        from models.fixtures.registry import as_task

        task = as_task(task[len("fixture "):])  # its labels (units, family)

    def num(v):
        return math.inf if v is None else float(v)

    bnd = tuple((float(b["x"]), tuple((num(lo), num(hi)) for lo, hi in b["pieces"]))
                for b in js["boundary"])
    closed = tuple(tuple(tuple(c) for c in b["closed"]) for b in js["boundary"]
                   if "closed" in b)
    box = js.get("box")
    proved = grid[:, :, 5] == 1.0 if len(head) == 6 else np.zeros((ny, nx), dtype=bool)
    rho_p = js.get("paper_point_spectral_radius")
    return GainMap(
        task=task, user=js["user"], x_name=names[0], y_name=names[1],
        x=_readonly(xs), y=_readonly(ys), x_unit=js["x_unit"], y_unit=js["y_unit"],
        stable=_readonly(grid[:, :, 2] == 1.0), spectral_radius=_readonly(grid[:, :, 3]),
        convergence_time_s=_readonly(grid[:, :, 4]),
        step_s=_readonly(np.full((ny, nx), math.nan)), boundary=bnd,
        boundary_method=js["boundary_method"], boundary_closed=closed,
        fixed=MappingProxyType(dict(js.get("fixed", {}))),
        paper_point=tuple(float(v) for v in js["paper_point"]),
        method=js.get("method", "read from a CSV written before the method was saved"),
        paper_point_spectral_radius=math.nan if rho_p is None else float(rho_p),
        paper_point_in_map=bool(js.get("paper_point_in_map", True)),
        y_spacing=js.get("y_spacing", "linear"),
        box=None if box is None else {k: (float(a), float(b)) for k, (a, b) in box.items()},
        certified=js.get("certified"), box_note=js.get("box_note", ""),
        proved=_readonly(proved), paper_point_proved=bool(js.get("paper_point_proved", False)))
