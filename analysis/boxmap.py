r"""Gain maps for every operator in an impedance box (issue 13).

:func:`analysis.gainmap.gain_map` with a keyword of
:data:`analysis.robust.BOX_KEYWORDS` given as a range ``(lo, hi)`` comes
here.  A cell of such a map is "stable" only when it is stable for the
whole box, as far as the methods below can tell, and the map says which
parts are proved:

* the exact boundary (a ``k_d`` axis as ``y``): at every ``x`` value the
  ``k_d`` set stable for EVERY operator in the box,
  :func:`analysis.robust.robust_stable_kd` -- certified by the Edge Theorem
  on the tick-rate loop or by branch and bound on the lifted camera loop,
  NOT certified where it falls back to sampled operators; its
  ``certified`` flag is passed through (:attr:`GainMap.certified`);
* the cells: the largest spectral radius over the sampled operators (the
  box's vertices and centre, every enumerated human delay;
  :func:`analysis.boxdesign.sampled_operators`), a LOWER bound of the
  worst radius over the box; a cell is stable when that radius is below 1
  and, where the boundary is computed, its ``k_d`` lies in the robust set
  (a cell stable at every sample but outside the robust set is shown
  unstable: some operator of the box destabilises it).  Without a
  ``k_d`` axis there is no robust set, the cells are sampled only, and the
  map is NOT certified.

The convergence time of a cell is that of the worst sampled radius (the
slowest sampled operator), infinite where the cell is unstable.

Cost: one map per sampled operator (at most
:data:`analysis.gainmap.MAX_CELLS` cell evaluations in all) and one robust
set per column, measured at load 19 on 2 cores: 0.05-1 s at the tick rate
(Edge Theorem), 1-8 s on the lifted loop (branch and bound, 1-3 axes), so a
lifted box map of 200 columns takes minutes; 20-50 columns draw the
boundary well.
"""

from __future__ import annotations

import dataclasses
import warnings
from types import MappingProxyType

import numpy as np

__all__ = ["box_gain_map"]


def box_gain_map(task, user, *, x, y, method="auto", chunk_cells=65536, progress=None,
                 boundary=True, y_spacing="linear", **params):
    """A gain map over an operator box (see the module docstring).

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.gainmap.gain_map` (``user="human"``).
    x, y, method, chunk_cells, progress, boundary, y_spacing
        As for :func:`analysis.gainmap.gain_map`; ``progress`` (a callable
        or True) counts the cells of every sampled operator's map.
    **params
        Its fixed keywords; those of :data:`analysis.robust.BOX_KEYWORDS`
        may be ranges ``(lo, hi)`` (not an axis at the same time).

    Returns
    -------
    GainMap
        With ``box`` (the ranges), ``certified`` and ``box_note`` set;
        ``spectral_radius`` the worst over the sampled operators.
    """
    from .boxdesign import sampled_operators
    from .gainmap import _at_axis_value, _pieces_over, _timing_counts, gain_map
    from .map_axes import _convergence_time_where
    from .robust import robust_stable_kd, split_box
    from .spectral import _resolve
    from .stability import StabilityWarning

    fixed, box = split_box(params)
    names = []
    for ax in (x, y):
        try:
            names.append(ax[0])
        except (TypeError, IndexError):
            names.append(None)
    for name in names:
        if name in box:
            raise TypeError(f"{name!r} is a map axis and cannot also be a range")
    if not box:
        return gain_map(task, user, x=x, y=y, method=method, chunk_cells=chunk_cells,
                        progress=progress, boundary=boundary, y_spacing=y_spacing, **fixed)
    if user != "human":
        raise ValueError(f"a range of {tuple(box)} needs user='human' (got {user!r})")
    design = _resolve(task, user, fixed)
    ops = sampled_operators(design, box)
    from .gainmap import MAX_CELLS, _parse_axis

    cells = _parse_axis(x, "x")[3] * _parse_axis(y, "y")[3]
    if cells * len(ops) > MAX_CELLS:
        raise ValueError(f"x, y: {cells} cells times the box's {len(ops)} sampled operators "
                         f"is {cells * len(ops)} cell evaluations (allowed: at most "
                         f"{MAX_CELLS}, analysis.gainmap.MAX_CELLS); fewer cells or a "
                         f"smaller box ({', '.join(box)})")
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(desc=f"{task}/{user} box map", unit="cell", unit_scale=True, delay=1.5,
                   leave=False)
        progress = bar.update
    try:
        maps = [gain_map(task, user, x=x, y=y, method=method, chunk_cells=chunk_cells,
                         progress=progress if callable(progress) else None, boundary=False,
                         y_spacing=y_spacing, **fixed, **op) for op in ops]
    finally:
        if bar is not None:
            bar.close()
    m0 = maps[0]
    stack = np.stack([np.asarray(m.spectral_radius) for m in maps])
    k_worst = np.argmax(stack, axis=0)
    rho = np.take_along_axis(stack, k_worst[None], axis=0)[0]
    step = np.take_along_axis(np.stack([np.asarray(m.step_s) for m in maps]),
                              k_worst[None], axis=0)[0]
    paper_rho = max(float(m.paper_point_spectral_radius) for m in maps)
    stable = rho < 1.0
    # unstable for the box is proved where some sampled operator's cell is
    # proved unstable (its map's proof); stable only by a certified robust set
    proved_unstable = np.any(np.stack([np.asarray(m.proved) & ~np.asarray(m.stable)
                                       for m in maps]), axis=0)
    proved_stable = np.zeros(stable.shape, dtype=bool)
    xs, ys = np.asarray(m0.x), np.asarray(m0.y)
    bnd, closed = (), ()
    ops_txt = (f"{len(ops)} sampled operators (vertices and centre"
               + (", every delay tick" if "human_delay" in box else "") + ")")
    if boundary and m0.y_name == "k_d":
        st0 = _timing_counts(design)
        out, ends, n_cert, methods, col_ok = [], [], 0, set(), []
        for xv in xs:
            p = dict(fixed)
            _at_axis_value(p, m0.x_name, float(xv), st0)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", StabilityWarning)
                res = robust_stable_kd(task, user, **p, **box)
            pieces, cl = _pieces_over(res, float(ys[-1]))
            out.append((float(xv), pieces))
            ends.append(cl)
            n_cert += bool(res.certified)
            methods.add(res.method)
            col_ok.append((bool(res.certified), float(res.tolerance)))
        bnd, closed = tuple(out), tuple(ends)
        certified = n_cert == len(xs)
        inside = np.zeros(stable.shape, dtype=bool)
        for j, (_, pieces) in enumerate(bnd):
            for (lo, hi), (c_lo, _) in zip(pieces, closed[j]):
                inside[:, j] |= ((ys > lo) | (c_lo & (ys == lo))) & (ys < hi)
        n_cut = int(np.count_nonzero(stable & ~inside))
        stable &= inside
        # a stable cell is proved for the whole box where its column's set is
        # certified and its k_d lies inside a piece by more than the set's
        # tolerance (the pieces are proved with their ends moved in by it;
        # an end at the domain's edge is exact).  Outside the set is not a
        # proof of instability (a narrow stable window may be missed)
        for j, (_, pieces) in enumerate(bnd):
            cert, tol = col_ok[j]
            if not cert:
                continue
            for lo, hi in pieces:
                in_piece = ((ys > lo) | ((ys == lo) & (lo == 0.0))) & (ys < hi)
                proved_stable[:, j] |= (in_piece & ((lo == 0.0) | (ys > lo + tol))
                                        & ((hi >= 1.0) | (ys < hi - tol)))
        proved_stable &= stable
        bmethod = (f"{' + '.join(sorted(methods))}: the k_d set stable for every operator "
                   f"in the box (analysis.robust.robust_stable_kd) at each of the {len(xs)} "
                   f"columns, " + ("certified at every column" if certified else
                                   f"NOT certified at {len(xs) - n_cert} of {len(xs)} "
                                   f"columns (sampled operators, or sub-boxes left "
                                   f"undecided: the sets' notes say which)"))
        note = (f"cells: the largest spectral radius over {ops_txt} (a lower bound of the "
                f"box's worst), stable only inside the robust k_d set ({n_cut} cells stable "
                f"at every sample but outside it shown unstable); "
                + ("certified: every stable cell is proved stable for every operator in the "
                   "box" if certified else "NOT certified: a robust set is not proved "
                   "at some column (boundary_method)"))
    else:
        certified = False
        why = ("not computed" if not boundary else
               f"not available over an operator box: analysis.robust gives k_d sets, "
               f"y is {m0.y_name}")
        bmethod = why
        note = (f"NOT certified: cells are the largest spectral radius over {ops_txt}, a "
                f"necessary condition only (no robust set without a k_d axis as y)")
    t100 = _convergence_time_where(np.asarray(rho, dtype=float),
                                   np.asarray(step, dtype=float), stable)
    proved = (stable & proved_stable) | (~stable & proved_unstable)
    n_np = int(proved.size - np.count_nonzero(proved))
    note += (f"; {n_np} of {proved.size} cells not proved (stable: proved only inside a "
             f"certified robust set by more than its tolerance; unstable: where a sampled "
             f"operator's cell is proved unstable)")
    return dataclasses.replace(
        m0, stable=_ro(stable), spectral_radius=_ro(rho), convergence_time_s=_ro(t100),
        step_s=_ro(step), boundary=bnd, boundary_method=bmethod, boundary_closed=closed,
        fixed=MappingProxyType({k: v for k, v in m0.fixed.items() if k not in box}),
        paper_point_spectral_radius=paper_rho,
        method=m0.method + f"; worst over {ops_txt}; over the box: {n_np} of "
                           f"{proved.size} cells not proved",
        box={k: (float(lo), float(hi)) for k, (lo, hi) in box.items()},
        certified=bool(certified), box_note=note, proved=_ro(proved),
        paper_point_proved=False)


def _ro(a):
    a = np.array(a)
    a.flags.writeable = False
    return a
