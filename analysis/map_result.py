"""The result of a gain map: :class:`GainMap` (cells, exact boundary, design
point, JSON and CSV forms).

Part of :mod:`analysis.gainmap` (its module docstring describes the map);
the names are re-exported there.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from models.params import paper_design

__all__ = ["GainMap"]


# ----------------------------------------------------------------- result
def _readonly(a):
    a = np.array(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class GainMap:
    """A computed gain map (see :func:`gain_map`).

    Arrays are indexed ``[i_y, i_x]`` (rows along ``y``), as
    :func:`matplotlib.pyplot.pcolormesh` expects.

    Attributes
    ----------
    task, user : str
    x_name, y_name : str
        Axis keywords.
    x, y : ndarray
        Axis values actually evaluated (timing axes snapped to whole ticks).
    x_unit, y_unit : str
        SI units of the axes.
    stable : ndarray of bool, (ny, nx)
        Asymptotically stable: spectral radius < 1 (where the radius is not
        certified and a certified zero count decided, the count).
    proved : ndarray of bool, (ny, nx)
        The cell's stable/unstable verdict is proved
        (:class:`analysis.spectral.RadiusVerdict`): its certified radius is
        more than ``1e-9 max(1, rho)`` (the certified error) from 1, or a
        certified count of the zeros in ``|z| < 1`` decided it, or the
        loop has the exact root ``z = 1`` (``k_d = 0`` without operator
        feedback).  False at cells within the tolerance of 1 that no count
        decides.  On eigenvalues (``method="eigvals"``, loops without
        closed-form coefficients: controller elements, coupled fixtures) a
        power or Stein certificate of the cell's closed-loop matrix proves
        it where one holds (:mod:`analysis.matrix_verdict`; not within
        rounding of ``rho = 1``).  Over an operator box
        (:mod:`analysis.boxmap`): a stable cell is proved only when the
        robust ``k_d`` set is certified at its column, an unstable one when
        a sampled operator's cell is proved unstable.  :attr:`n_not_proved`
        counts the others; ``method``, the CSV column ``proved`` and the
        boundary JSON (``not_proved``) say the same.
    spectral_radius : ndarray, (ny, nx)
        Per model step.
    convergence_time_s : ndarray, (ny, nx)
        Time for the error to fall by 100 (s); inf where unstable.
    step_s : ndarray, (ny, nx)
        Model step of each cell (s): the sensor period.
    boundary : tuple of (float, tuple of (float, float))
        For each ``x`` value, the exact stable pieces ``(lo, hi)`` of the
        ``y`` parameter over its whole domain (not only the map's range);
        empty when not computed.
    boundary_method : str
        Method and tolerance of the boundary (from :mod:`analysis.stability`).
    fixed : Mapping
        Every other keyword, as evaluated.
    paper_point : tuple of float
        The paper's design values ``(x, y)`` of the two axis parameters
        (:func:`models.params.paper_design`).
    method : str
        How the cells were evaluated.
    paper_point_spectral_radius : float
        Spectral radius of the design at ``paper_point`` with the map's fixed
        keywords (>= 1: the design is unstable).
    paper_point_in_map : bool
        True when ``paper_point`` lies inside the map's axis ranges.
    paper_point_proved : bool
        The design point's stable/unstable verdict is proved (its radius is
        the eigenvalue one; the proof by the map's method, as for a cell:
        :attr:`proved`).
    boundary_closed : tuple of tuple of (bool, bool)
        For each ``x`` value, whether each piece of :attr:`boundary`
        includes its ends (:attr:`analysis.stability.StableSet.closed`: only
        an admissible, stable end of the range, e.g. ``k_d = 0`` on the path
        with the operator, ``[0, hi)``); empty when not computed.
    y_spacing : {"linear", "logit"}
        How the ``y`` values are spaced (``"logit"``: uniform in
        ``ln(k_d / (1 - k_d)) = ln g``, for a ``k_d`` axis whose boundary is
        near 1).
    box : dict or None
        An operator box ``{name: (lo, hi)}`` (:mod:`analysis.boxmap`): the
        cells and the boundary are then for every operator in it.
    certified : bool or None
        Over a box: the boundary is certified at every column (the Edge
        Theorem) and so every stable cell is proved stable for the whole
        box; False otherwise (sampled operators).  None for a point map.
    box_note : str
        Over a box: what the cells and the boundary are and what is proved.
    """

    task: str
    user: str
    x_name: str
    y_name: str
    x: np.ndarray
    y: np.ndarray
    x_unit: str
    y_unit: str
    stable: np.ndarray
    spectral_radius: np.ndarray
    convergence_time_s: np.ndarray
    step_s: np.ndarray
    boundary: tuple
    boundary_method: str
    fixed: MappingProxyType
    paper_point: tuple
    method: str
    paper_point_spectral_radius: float = math.nan
    paper_point_in_map: bool = True
    boundary_closed: tuple = ()
    y_spacing: str = "linear"
    box: dict | None = None
    certified: bool | None = None
    box_note: str = ""
    proved: np.ndarray | None = None
    paper_point_proved: bool = False

    def __post_init__(self):
        if self.proved is None:  # built without proofs (an older pickle): none
            object.__setattr__(self, "proved", _readonly(np.zeros(np.shape(self.stable),
                                                                  dtype=bool)))
        elif np.shape(self.proved) != np.shape(self.stable):
            raise ValueError(f"proved: shape {np.shape(self.proved)} is not the cells' "
                             f"{np.shape(self.stable)}")

    def __reduce__(self):
        # picklable (a worker process returns it; scripts/gain_map.py): the
        # mapping proxy travels as a dict, the arrays come back read-only
        state = {k: (dict(v) if isinstance(v, MappingProxyType) else v)
                 for k, v in self.__dict__.items()}
        return (_unpickle_gain_map, (state,))

    @property
    def shape(self):
        """``(ny, nx)``."""
        return self.stable.shape

    @property
    def n_not_proved(self):
        """Number of cells whose verdict is not proved (:attr:`proved`)."""
        return int(np.size(self.proved) - np.count_nonzero(self.proved))

    #: Most not-proved cells listed by :meth:`not_proved_dict` (the count is
    #: always complete).
    NOT_PROVED_LISTED = 100

    def not_proved_dict(self):
        """JSON-ready ``{"count", "of", "cells", "listed"}``: the number of
        cells not proved, of how many, and the ``[x, y]`` of the first
        :attr:`NOT_PROVED_LISTED` of them (rows of ``y`` in order)."""
        iy, ix = np.nonzero(~np.asarray(self.proved))
        cap = self.NOT_PROVED_LISTED
        return {"count": int(iy.size), "of": int(np.size(self.proved)),
                "cells": [[float(self.x[j]), float(self.y[i])]
                          for i, j in zip(iy[:cap].tolist(), ix[:cap].tolist())],
                "listed": int(min(cap, iy.size))}

    def summary(self):
        """One line: cells, stable share and, when any, how many are not proved."""
        ny, nx = self.shape
        line = f"{nx} x {ny} cells, {float(np.mean(self.stable)):.0%} stable"
        if self.n_not_proved:
            line += f", {self.n_not_proved} not proved"
        if not self.paper_point_proved and not math.isnan(self.paper_point_spectral_radius):
            line += ", design point not proved"
        return line

    def __repr__(self):
        task = self.task if isinstance(self.task, str) else f"fixture {self.task.name}"
        return (f"GainMap({task}/{self.user}, {self.x_name} x {self.y_name}: "
                f"{self.summary()}; {self.method})")

    @property
    def off_design(self):
        """The fixed keywords whose values differ from the paper's design
        (``{name: value}``; no arm, lever arm 0.1 m): when not empty, the
        paper's point on the map is not the paper's design."""
        paper = dict(paper_design(self.task, self.user), arm_mass=0.0, arm_damping=0.0,
                     arm_stiffness=0.0, lever_arm=0.1)
        out = {}
        for k, v in self.fixed.items():
            p = paper.get(k, 0.0)
            if isinstance(v, str) or isinstance(p, str):
                if v != p:
                    out[k] = v
            elif not math.isclose(float(v), float(p), rel_tol=1e-12, abs_tol=1e-15):
                out[k] = v
        for k, (lo, hi) in (self.box or {}).items():  # an operator box
            out[k] = f"{lo:g}:{hi:g}"
        return out

    @property
    def paper_point_stable(self):
        """True when the design at ``paper_point`` is stable."""
        return bool(self.paper_point_spectral_radius < 1.0)

    def paper_point_warning(self):
        """One line on an unstable or off-map design point, else None."""
        px, py = self.paper_point

        def unit(u):
            return "" if u == "1" else f" {u}"

        where = (f"({self.x_name} = {px:g}{unit(self.x_unit)}, "
                 f"{self.y_name} = {py:g}{unit(self.y_unit)})")
        parts = []
        if not self.paper_point_stable:
            parts.append(f"the design point {where} is UNSTABLE (spectral radius "
                         f"{self.paper_point_spectral_radius:.4g}"
                         + ("" if self.paper_point_proved else "; not proved") + ")")
        if not self.paper_point_in_map:
            parts.append(f"the design point {where} lies outside the map")
        return "; ".join(parts) or None

    def boundary_dict(self):
        """JSON-ready boundary: x_name, y_name, units, method, boundary list.

        ``boundary`` is a list of ``{"x": value, "pieces": [[lo, hi], ...]}``
        (``hi`` may be ``Infinity`` for an unbounded parameter such as the
        force, written as the JSON extension ``Infinity`` by :mod:`json`; use
        :func:`save_gain_map`, which writes ``null`` instead).
        """
        return {
            "task": self.task, "user": self.user,
            "x_name": self.x_name, "y_name": self.y_name,
            "x_unit": self.x_unit, "y_unit": self.y_unit,
            "boundary": [dict({"x": float(xv),
                               "pieces": [[float(a), float(b)] for a, b in pcs]},
                              **({"closed": [list(c) for c in self.boundary_closed[i]]}
                                 if i < len(self.boundary_closed) else {}))
                         for i, (xv, pcs) in enumerate(self.boundary)],
            "boundary_method": self.boundary_method,
            "fixed": {k: (v if isinstance(v, str) else float(v))
                      for k, v in self.fixed.items()},
            "paper_point": [float(v) for v in self.paper_point],
            "paper_point_stable": self.paper_point_stable,
            "paper_point_spectral_radius": float(self.paper_point_spectral_radius),
            "paper_point_in_map": bool(self.paper_point_in_map),
            "paper_point_proved": bool(self.paper_point_proved),
            "y_spacing": self.y_spacing,
            "method": self.method,
            "not_proved": self.not_proved_dict(),
            **({} if self.box is None else {
                "box": {k: [float(lo), float(hi)] for k, (lo, hi) in self.box.items()},
                "certified": bool(self.certified), "box_note": self.box_note}),
        }

    def csv_text(self):
        """CSV of every cell: x, y, stable, spectral radius, convergence time,
        proved (1 when the cell's verdict is proved, :attr:`proved`; the
        last column, so that readers of the first five keep working)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([f"{self.x_name} [{self.x_unit}]", f"{self.y_name} [{self.y_unit}]",
                    "stable", "spectral_radius", "convergence_time_s", "proved"])
        t = np.asarray(self.convergence_time_s, dtype=float).ravel()
        t = np.where(np.isinf(t), np.inf, t)  # written "inf"

        def column(a):  # repr of every float, formatted in C by the list's repr
            text = repr(np.asarray(a, dtype=float).ravel().tolist())[1:-1]
            return text.split(", ") if text else []

        if np.ndim(self.x) == 1 and np.ndim(self.y) == 1:
            # the axes' values formatted once each, repeated (rows of y,
            # x fastest: np.meshgrid's order), not once per cell
            xs, ys = column(self.x), column(self.y)
            cx, cy = xs * len(ys), [v for v in ys for _ in xs]
        else:
            X, Y = np.meshgrid(self.x, self.y)
            cx, cy = column(X), column(Y)
        cols = [cx, cy,
                ["1" if s else "0" for s in self.stable.ravel().tolist()],
                column(self.spectral_radius), column(t),
                ["1" if s else "0" for s in np.asarray(self.proved).ravel().tolist()]]
        body = "\n".join(",".join(row) for row in zip(*cols))
        return buf.getvalue() + (body + "\n" if body else "")


def _unpickle_gain_map(state):
    state = {k: (_readonly(v) if isinstance(v, np.ndarray) else v)
             for k, v in state.items()}
    state["fixed"] = MappingProxyType(state["fixed"])
    return GainMap(**state)
