r"""The controller's transparency trade-off: cost against the robust ``k_d`` range.

Each controller element (force filter, virtual mass, velocity loop) that
stabilises the operator's arm loop costs transparency: the operator needs
more force to move the tool (:mod:`analysis.controller_design`).
:func:`controller_tradeoff` scans each element given as a range on its own
(the others as given, off by default) with
:func:`analysis.controller_design.recommend_controller`, over one operator
or an operator box, and picks the element and setting of least cost whose
design meets every requirement.  :func:`plot_controller_tradeoff` draws the
curves (computation here, drawing there):

* left: the largest ``k_d`` that meets the gain margin at every grid force
  for every operator in the box, and the largest stable ``k_d``, against
  the force factor ``|Y_0| / |Y|`` (how much more force moves the tool at
  the same velocity);
* right: the gain margin at a reference ``k_d`` (default the paper's 0.08)
  for every operator, ``g_hi / g`` with ``g = k_d / (1 - k_d)`` and
  ``g_hi`` the upper end of the stable piece holding it (the worst force is
  the largest, :mod:`analysis.design`), against the same cost.

Every point carries the certified flag of the sets behind it; the title
says "certified" only when all are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["ControllerTradeoff", "controller_tradeoff", "plot_controller_tradeoff",
           "ELEMENTS"]

#: The controller elements and their default search ranges per task family
#: (Hz; kg on the path, kg m^2 on the cone; Hz).
ELEMENTS = {
    "path": dict(force_filter_hz=(1.0, 40.0), virtual_mass=(0.1, 10.0),
                 velocity_bandwidth_hz=(1.0, 40.0)),
    "rcm": dict(force_filter_hz=(1.0, 40.0), virtual_mass=(1e-3, 0.1),
                velocity_bandwidth_hz=(1.0, 40.0)),
}


def _g(k):
    return math.inf if k >= 1.0 else k / (1.0 - k)


def _gain_margin_at(pieces, k_ref):
    """``g_hi / g_ref`` of the piece holding ``k_ref`` (inf for an unbounded
    piece), or None when no piece holds it."""
    for lo, hi in pieces:
        if lo < k_ref < hi or (lo == 0.0 and k_ref == 0.0):
            return _g(hi) / _g(k_ref) if k_ref > 0 else math.inf
    return None


@dataclass(frozen=True)
class ControllerTradeoff:
    """Result of :func:`controller_tradeoff`.

    Attributes
    ----------
    task, user : str
    designs : tuple of analysis.controller_design.ControllerDesign
        One scan per element, in the order given.
    best : int or None
        Index in :attr:`designs` of the element whose recommended setting
        has the least force factor among those with a design meeting every
        requirement (None when none has).
    k_ref : float
        Reference ``k_d`` of the gain-margin curves.
    certified : bool
        Every stable set behind every scan is certified.
    box : dict
        The operator box (empty: one operator).
    """

    task: str
    user: str
    designs: tuple
    best: int | None
    k_ref: float
    certified: bool
    box: dict = field(default_factory=dict)

    def rows(self):
        """The curves: one dict per evaluated setting, ``element``,
        ``value``, ``feasible``, ``force_factor``, ``kd_max_gm`` (largest
        ``k_d`` meeting the gain margin, None if none), ``kd_max_stable``,
        ``gain_margin_at_ref`` (None when ``k_ref`` is not stable)."""
        out = []
        for d in self.designs:
            for r in d.scan:
                gm_hi = max((p[1] for p in r["kd_pieces"]), default=None)
                st_hi = max((p[1] for p in r["stable_kd"]), default=None)
                out.append(dict(element=d.variable, value=r["value"],
                                feasible=r["feasible"], force_factor=r["force_factor"],
                                kd_max_gm=gm_hi, kd_max_stable=st_hi,
                                gain_margin_at_ref=_gain_margin_at(r["stable_kd"],
                                                                   self.k_ref)))
        return out

    def csv_text(self):
        """The rows as CSV (empty cells for None)."""
        keys = ("element", "value", "feasible", "force_factor", "kd_max_gm",
                "kd_max_stable", "gain_margin_at_ref")
        lines = [",".join(keys)]
        for r in self.rows():
            lines.append(",".join("" if r[k] is None else
                                  (repr(r[k]) if isinstance(r[k], float) else str(r[k]))
                                  for k in keys))
        return "\n".join(lines) + "\n"

    def to_dict(self):
        """JSON-ready dict: every scan's :meth:`to_dict`, the best element,
        the curves."""
        return dict(task=self.task, user=self.user, k_ref=self.k_ref,
                    certified=self.certified,
                    box={k: list(v) for k, v in self.box.items()},
                    best=None if self.best is None else self.designs[self.best].variable,
                    designs=[d.to_dict() for d in self.designs], rows=self.rows())

    def describe(self):
        """Printout: the best element first, then every scan's describe()."""
        if self.best is None:
            head = ("NO DESIGN: no element in its range meets every requirement"
                    + (" for every operator in the box" if self.box else ""))
        else:
            b = self.designs[self.best]
            head = (f"least transparency cost: {b.variable} = {b.recommended:.6g} "
                    f"(force x{b.recommended_cost:.4f}), {b.verdict()}")
        return "\n\n".join([head] + [d.describe() for d in self.designs])


def controller_tradeoff(task, user, *, elements=None, k_ref=0.08, **kwargs):
    """Scan each controller element alone and pick the cheapest design.

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.controller_design.recommend_controller`.
    elements : dict, optional
        ``{name: (lo, hi)}`` of ``force_filter_hz``, ``virtual_mass``,
        ``velocity_bandwidth_hz`` (default :data:`ELEMENTS` of the task).
    k_ref : float, optional
        Reference ``k_d`` of the gain-margin curve (default 0.08, the paper's).
    **kwargs
        Passed to every :func:`~analysis.controller_design.recommend_controller`
        call (requirements, forces, ``n_values``, model keywords, operator
        ranges).

    Returns
    -------
    ControllerTradeoff

    Raises
    ------
    ValueError
        An empty or unknown element, or a bad ``k_ref`` (named).
    """
    from .controller_design import recommend_controller

    if not (isinstance(k_ref, (int, float)) and 0.0 <= float(k_ref) < 1.0):
        raise ValueError(f"k_ref={k_ref!r} is outside [0, 1)")
    fam = "rcm" if task == "rcm" else "path"
    elements = dict(ELEMENTS[fam] if elements is None else elements)
    if not elements:
        raise ValueError("elements={} is empty (give at least one of "
                         "force_filter_hz, virtual_mass, velocity_bandwidth_hz)")
    for k in elements:
        if k not in ELEMENTS["path"]:
            raise ValueError(f"elements: {k!r} is not one of {', '.join(ELEMENTS['path'])}")
        if k in kwargs:
            raise ValueError(f"{k} is given both as an element range and as a keyword")
    designs = tuple(recommend_controller(task, user, **{k: tuple(v)}, **kwargs)
                    for k, v in elements.items())
    ok = [i for i, d in enumerate(designs)
          if d.recommended is not None and d.design is not None and d.design.feasible]
    best = min(ok, key=lambda i: designs[i].recommended_cost) if ok else None
    return ControllerTradeoff(task=task, user=user, designs=designs, best=best,
                              k_ref=float(k_ref),
                              certified=all(d.certified for d in designs),
                              box=dict(designs[0].box))


_STYLE = {"force_filter_hz": ("C0", "o", "force filter"),
          "virtual_mass": ("C3", "s", "virtual mass"),
          "velocity_bandwidth_hz": ("C2", "^", "velocity loop")}


def _verdict_of(d):
    """The verdict of a ControllerDesign's to_dict() (older files: derived)."""
    if "verdict" in d:
        return d["verdict"]
    if d["recommended"] is None or (d["candidates"] and d["design"] is None):
        return "NO DESIGN"
    return "PROVED" if d["proved"] else "NOT proved"


def _logit_k(t):
    """The left panel's ``k_d`` axis is logit when some curve passes 0.9."""
    ks = [r[k] for r in t["rows"] for k in ("kd_max_gm", "kd_max_stable") if r[k]]
    return bool(ks) and max(ks) > 0.9


def _design_stars(t, *, ms=14.0, step=6.0, near=0.03):
    """The design stars of a tradeoff dict: ``[(variable, x, y, size)]``.

    ``x`` is the extra force ``recommended_cost - 1``, ``y`` the design's
    ``k_d``.  Two stars overlap when they are closer than ``near`` of the
    panel's data span on both axes, measured as drawn (``log10 x``; ``y``
    linear, or ``logit`` when the panel is, :func:`_logit_k`).  Overlapping
    stars nest: the first of a group is drawn largest (``ms + step (n -
    1)`` points), the last ``ms``, so every one stays visible.  Designs
    without a recommended setting or a ``k_d`` have no star.
    """
    def fx(x):
        return math.log10(x) if x > 0 else -300.0

    logit = _logit_k(t)

    def fy(y):
        return math.log(y / (1.0 - y)) if logit and 0 < y < 1 else y

    pts = []
    for d in t["designs"]:
        des = d["design"]
        if d["recommended"] is not None and des is not None and des.get("k_d"):
            pts.append((d["variable"], float(d["recommended_cost"]) - 1.0,
                        float(des["k_d"])))
    if not pts:
        return []
    xs = [fx(x) for _, x, _ in pts] + [fx(r["force_factor"] - 1.0) for r in t["rows"]]
    ys = [fy(y) for _, _, y in pts] + [fy(r[k]) for r in t["rows"]
                                      for k in ("kd_max_gm", "kd_max_stable") if r[k]]
    xs = [x for x in xs if x > -300.0]
    tol_x = near * max(max(xs) - min(xs), 1.0) if xs else 0.0
    tol_y = near * max(max(ys) - min(ys), 1e-12)
    group = list(range(len(pts)))           # overlapping stars share a group
    for i in range(len(pts)):
        for j in range(i):
            if (abs(fx(pts[i][1]) - fx(pts[j][1])) <= tol_x
                    and abs(fy(pts[i][2]) - fy(pts[j][2])) <= tol_y):
                old, new = group[i], group[j]
                group = [new if g == old else g for g in group]
    out = []
    for i, (var, x, y) in enumerate(pts):
        members = [k for k in range(len(pts)) if group[k] == group[i]]
        out.append((var, x, y, ms + step * (len(members) - 1 - members.index(i))))
    return out


def _plain_minor_log(axis):
    """Label ``axis``'s (a log-scaled matplotlib axis) minor ticks with
    plain numbers, on the ticks a :class:`matplotlib.ticker.LogFormatter`
    with ``minor_thresholds=(2, 0.5)`` labels (every minor tick within half
    a decade, a subset up to two decades, none beyond)."""
    from matplotlib.ticker import Formatter, LogFormatterSciNotation

    class _Plain(Formatter):
        def __init__(self):
            self.inner = LogFormatterSciNotation(labelOnlyBase=False,
                                                 minor_thresholds=(2, 0.5))

        def set_axis(self, ax):
            super().set_axis(ax)
            self.inner.set_axis(ax)

        def set_locs(self, locs):
            self.inner.set_locs(locs)

        def __call__(self, x, pos=None):
            return f"{x:.3g}" if self.inner(x, pos) else ""

    axis.set_minor_formatter(_Plain())


def plot_controller_tradeoff(result, axes=None):
    """Draw :class:`ControllerTradeoff`: robust ``k_d`` range and gain margin
    against the transparency cost.

    Parameters
    ----------
    result : ControllerTradeoff or dict
        The result or its :meth:`ControllerTradeoff.to_dict` (a saved JSON
        redrawn without computing).
    axes : (matplotlib.axes.Axes, matplotlib.axes.Axes), optional
        Two axes (new figure when None).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.transforms import blended_transform_factory

    t = result if isinstance(result, dict) else result.to_dict()
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(12, 5.2 + 0.45 * len(t["designs"])))
    else:
        fig = axes[0].figure
    ax1, ax2 = axes
    rows = t["rows"]
    unit = {"force_filter_hz": "Hz", "velocity_bandwidth_hz": "Hz",
            "virtual_mass": "kg m^2" if t["task"] == "rcm" else "kg"}
    # the design stars above every curve; coincident designs nest
    stars = {var: (x, y, size) for var, x, y, size in _design_stars(t)}
    for d in t["designs"]:
        var = d["variable"]
        col, mk, lab = _STYLE[var]
        rs = sorted((r for r in rows if r["element"] == var),
                    key=lambda r: r["force_factor"])
        x = [r["force_factor"] - 1.0 for r in rs]
        gm_req = d["requirements"]["min_gain_margin"]
        ax1.plot([xi for xi, r in zip(x, rs) if r["kd_max_gm"]],
                 [r["kd_max_gm"] for r in rs if r["kd_max_gm"]], "-", color=col,
                 marker=mk, ms=4, label=f"{lab}: largest k_d with GM >= {gm_req:g}")
        ax1.plot([xi for xi, r in zip(x, rs) if r["kd_max_stable"]],
                 [r["kd_max_stable"] for r in rs if r["kd_max_stable"]], ":",
                 color=col, lw=1, label=f"{lab}: largest stable k_d")
        bad = [xi for xi, r in zip(x, rs) if not r["kd_max_stable"]]
        if bad:  # along the bottom of the panel (no k_d to draw)
            ax1.plot(bad, [0.03] * len(bad), "x", color=col, ms=7, clip_on=False,
                     transform=blended_transform_factory(ax1.transData, ax1.transAxes),
                     label=f"{lab}: no stable k_d (drawn at the bottom)")
        gms = [(xi, r["gain_margin_at_ref"]) for xi, r in zip(x, rs)
               if r["gain_margin_at_ref"] is not None and math.isfinite(
                   r["gain_margin_at_ref"])]
        if gms:
            ax2.plot(*zip(*gms), "-", color=col, marker=mk, ms=4, label=lab)
        if var in stars:
            x_s, y_s, size = stars[var]
            ax1.plot([x_s], [y_s], "*", color=col, ms=size, mec="k", zorder=5,
                     label=f"{lab}: design {d['recommended']:.4g} {unit[var]}, "
                     f"k_d {y_s:.4g} ({_verdict_of(d)})")
    for ax in axes:
        ax.set_xscale("log")
        _plain_minor_log(ax.xaxis)
        ax.set_xlabel("extra force for the same hand velocity, |Y0|/|Y| - 1 "
                      f"({_cost_label(t)})")
        ax.grid(True, which="both", alpha=0.3)
    if _logit_k(t):
        ax1.set_yscale("logit")
    ax1.set_ylabel("k_d " + ("for every operator in the box" if t["box"] else
                             "(one operator)"))
    ax2.set_yscale("log")
    _plain_minor_log(ax2.yaxis)
    ax2.set_ylabel(f"gain margin at k_d = {t['k_ref']:g}"
                   + (" (worst over the box)" if t["box"] else ""))
    ax2.axhline(t["designs"][0]["requirements"]["min_gain_margin"], color="0.5", ls="--",
                lw=1, label="required gain margin")
    # the left panel's legend along the figure's foot: inside, with three
    # elements, it covered the curves
    handles, labels = ax1.get_legend_handles_labels()
    foot = 0.0
    if handles:
        ncol = min(3, len(t["designs"]))
        rows_l = -(-len(labels) // ncol)
        foot = (0.16 * rows_l + 0.1) / fig.get_figheight()
        leg = fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=ncol,
                         bbox_to_anchor=(0.5, 0.0))
        for h in leg.legend_handles:    # nested stars: one size in the legend
            if getattr(h, "get_marker", lambda: None)() == "*":
                h.set_markersize(12)
    ax2.legend(fontsize=7, loc="best")
    box = ", ".join(f"{k} {lo:g}-{hi:g}" for k, (lo, hi) in t["box"].items())
    how = {d["proof"].get(k) for d in t["designs"] if d.get("proof")
           for k in ("phase_margin_deg", "delay_margin_s")} - {None}
    cert = ("NOT certified: some k_d sets are not proved" if not t["certified"] else
            "k_d sets certified" + ("" if not how else
                                    "; the designs' phase and delay margins certified"
                                    if how == {"certified"} else
                                    "; phase and delay margins sampled"))
    fig.suptitle(f"{t['task']}/{t['user']}: transparency cost against robust k_d range"
                 + (f"\nbox {box}" if box else "") + f"\n({cert})", fontsize=10)
    fig.tight_layout(rect=(0.0, foot, 1.0, 1.0))
    return fig


def _cost_label(t):
    d = t["designs"][0]
    if d["operator_band_hz"]:
        return f"worst over {d['operator_band_hz'][0]:g}-{d['operator_band_hz'][1]:g} Hz"
    return f"at {d['operator_frequency_hz']:g} Hz"
