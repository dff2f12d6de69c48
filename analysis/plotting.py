r"""Figures of the analyses (compute functions return data; plots take ``ax=``).

:func:`plot_gain_map` draws a :class:`analysis.gainmap.GainMap`;
:func:`plot_rcm_views` (Figs. 2-5) and :func:`plot_path` draw a
:class:`models.simulate.SimulationResult` (nothing in :mod:`models` draws).
matplotlib is imported inside the functions, never at module import.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_gain_map", "plot_rcm_views", "plot_path"]

_LABELS = {
    "k_d": r"$k_d$", "force": "force $F$", "c_tau": r"$c_\tau$",
    "servo_period": "servo period $T$", "servo_delay": "servo delay",
    "sensor_latency": "sensor latency", "human_gain": "human gain $K_h$",
    "human_delay": "human delay", "c": "admittance $c$",
    "sensor_period": "sensor period", "error_scale": "error scale $s$",
    "arm_mass": "arm mass $M$", "arm_damping": "arm damping $B$",
    "arm_stiffness": "arm stiffness $K$", "lever_arm": "lever arm $r$",
    "force_filter_hz": "force filter cut-off $f_c$",
    "virtual_mass": "virtual mass $m_v$",
    "velocity_bandwidth_hz": "velocity bandwidth $f_v$",
}


def _wrap_items(text, width):
    """Break ``text`` into lines of about ``width`` characters at ``", "``
    (a ``name=value unit`` item is never split; the first two items, the
    two axis names, stay on one line)."""
    lines, cur = [], ""
    for i, part in enumerate(text.split(", ")):
        if cur and i > 1 and len(cur) + 2 + len(part) > width:
            lines.append(cur + ",")
            cur = part
        else:
            cur = f"{cur}, {part}" if cur else part
    return "\n".join(lines + [cur])


def plot_gain_map(result, ax=None, quantity="convergence_time_s", *, t_range=None):
    """Draw a gain map: colour mesh, colour bar, boundary and paper point.

    Parameters
    ----------
    result : GainMap
    ax : matplotlib.axes.Axes, optional
        Default: a new figure.
    quantity : {"convergence_time_s", "spectral_radius"}
        Colour of the stable cells (log scale for the convergence time
        ``t_100``, the time for the error to fall 100-fold); unstable cells
        are grey (in the legend).
    t_range : (float, float), optional
        Colour range of ``t_100`` (s), to share one scale between maps
        (:func:`analysis.gainmap.shared_time_range`); default this map's
        own range.  The spectral radius always spans ``[0, 1]``.

    Returns
    -------
    dict
        ``mesh``, ``colorbar``, ``boundary`` (list of Line2D), ``paper``
        (Line2D or None), ``unproved`` (the crosses on the cells whose
        verdict is not proved, :attr:`GainMap.proved`, in the legend with
        their count; None when every cell is proved) and ``ax``.

    Notes
    -----
    A map whose ``y_spacing`` is ``"logit"`` is drawn on a logit ``k_d``
    axis.  The star is labelled "paper design" only when every fixed
    keyword is the paper's (:attr:`GainMap.off_design` empty); otherwise
    it marks the paper's values of the two axes and names what differs.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.patches import Patch

    from .gainmap import _DOMAIN

    if quantity not in ("convergence_time_s", "spectral_radius"):
        raise ValueError(
            f"quantity={quantity!r} is not one of 'convergence_time_s', 'spectral_radius'"
        )
    if t_range is not None:
        lo, hi = (float(v) for v in t_range)
        if not (0 < lo < hi and np.isfinite(hi)):
            raise ValueError(f"t_range={t_range!r} must be (lo, hi) with 0 < lo < hi (s)")
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.8))
    vals = np.array(getattr(result, quantity), dtype=float)
    unstable = ~result.stable
    extend = "neither"
    if quantity == "convergence_time_s":
        vals = np.ma.masked_where(unstable | (vals <= 0), vals)
        finite = vals.compressed()
        if t_range is not None:
            norm = LogNorm(vmin=t_range[0], vmax=t_range[1])
            below = bool(finite.size and finite.min() < t_range[0] * (1 - 1e-12))
            above = bool(finite.size and finite.max() > t_range[1] * (1 + 1e-12))
            extend = {(True, True): "both", (True, False): "min",
                      (False, True): "max"}.get((below, above), "neither")
        else:
            norm = LogNorm(vmin=finite.min(), vmax=finite.max()) if finite.size and \
                finite.min() < finite.max() else None
        label = "$t_{100}$: time for the error to fall 100-fold (s)"
    else:
        vals = np.ma.masked_where(unstable, vals)
        norm = Normalize(vmin=0.0, vmax=1.0)
        label = r"spectral radius $\rho$ (per step)"
    ax.set_facecolor("0.8")
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
    mesh = ax.pcolormesh(result.x, result.y, vals, shading="nearest", cmap=cmap, norm=norm)
    cbar = ax.figure.colorbar(mesh, ax=ax, label=label, extend=extend)
    logit = getattr(result, "y_spacing", "linear") == "logit"
    if logit:
        from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

        ax.set_yscale("logit")
        ax.set_ylim(float(result.y[0]), float(result.y[-1]))
        ticks = [v for v in (0.001, 0.01, 0.1, 0.5, 0.9, 0.99, 0.999, 0.9999, 0.99999)
                 if result.y[0] <= v <= result.y[-1]]
        ax.yaxis.set_major_locator(FixedLocator(ticks))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.6g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    lines = []
    box = getattr(result, "box", None)
    boundary_label = "exact stability boundary"
    if box:  # an operator box (analysis.boxmap)
        boundary_label = ("boundary for every operator in the box ("
                          + ("certified" if result.certified else "NOT certified") + ")")
    if result.boundary:
        ylo, yhi = float(result.y[0]), float(result.y[-1])
        # ends of the scanned range are not stability boundaries
        if result.y_name in ("servo_delay", "sensor_latency", "human_delay"):
            edges = (ylo, yhi)
        else:
            edges = _DOMAIN.get(result.y_name, (None, None, None, None))[::2]
        npieces = max((len(p) for _, p in result.boundary), default=0)
        xs = np.array([b[0] for b in result.boundary])
        for k in range(npieces):
            for end in (0, 1):
                yv = np.array([p[k][end] if len(p) > k else np.nan
                               for _, p in result.boundary])
                keep = (yv >= ylo) & (yv <= yhi) & ~np.isin(yv, edges)
                yv = np.where(keep, yv, np.nan)
                if np.all(np.isnan(yv)):
                    continue
                (ln,) = ax.plot(xs, yv, color="crimson", lw=1.5,
                                label=boundary_label if not lines else None)
                lines.append(ln)
    px, py = result.paper_point
    paper = None
    rho_p = getattr(result, "paper_point_spectral_radius", float("nan"))
    unstable_p = bool(rho_p >= 1.0)
    off = getattr(result, "off_design", {})
    if off:
        from .gainmap import parameter_unit

        def _unit(k):
            try:
                u = parameter_unit(k, result.task)
            except (KeyError, ValueError):
                return ""
            return "" if u in ("", "1") else f" {u}"

        what = ", ".join(f"{k}={v:g}{_unit(k)}" if not isinstance(v, str) else f"{k}={v}"
                         for k, v in off.items())
        star_label = f"paper's {result.x_name}, {result.y_name} (not its design: {what})"
    else:
        star_label = "paper design"
    if not isinstance(result.task, str):  # a fixture: the paper's keywords, not its design
        from .gainmap import parameter_unit

        fam = "cone" if parameter_unit("force", result.task) == "N m" else "path"
        star_label = (f"paper's {fam} keywords" if star_label == "paper design" else
                      star_label.replace("paper's", f"paper's {fam}", 1))
    star_label += f" (UNSTABLE, $\\rho$ = {rho_p:.3g})" if unstable_p else ""
    if result.x[0] <= px <= result.x[-1] and result.y[0] <= py <= result.y[-1]:
        (paper,) = ax.plot([px], [py], marker="*", ms=14,
                           color="crimson" if unstable_p else "white", mec="black",
                           ls="none", label=star_label)
    else:  # never dropped silently: say where it is
        import textwrap

        # wrapped: a long off-design list must stay inside the axes (a
        # one-line note squeezed the map to a sliver under bbox_inches="tight")
        ax.annotate(textwrap.fill(star_label, width=60) + "\noutside the map: "
                    f"{result.x_name} = {px:.4g}, {result.y_name} = {py:.4g}",
                    xy=(0.02, 0.02), xycoords="axes fraction", fontsize="small",
                    color="crimson" if unstable_p else "black",
                    bbox=dict(boxstyle="round", fc="white", alpha=0.8))
    ax.set_xlabel(f"{_LABELS[result.x_name]} ({result.x_unit})")
    ax.set_ylabel(f"{_LABELS[result.y_name]} ({result.y_unit})"
                  + (", logit scale" if logit else ""))
    task = result.task if isinstance(result.task, str) else f"fixture {result.task.name}"
    title = f"{task} task, {result.user} user"
    if box:
        rng = ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in box.items())
        title += (f"\nevery operator in {rng}: "
                  + ("certified" if result.certified else "NOT certified (sampled)"))
    ax.set_title(title, fontsize="medium")
    if paper is not None:  # a long off-design list: wrapped, inside the figure
        paper.set_label(_wrap_items(paper.get_label(), 50))
    handles = list(lines[:1]) + ([paper] if paper is not None else [])
    if np.any(unstable):
        handles.append(Patch(facecolor="0.8", edgecolor="0.5",
                             label=(r"unstable (spectral radius $\geq$ 1)" if not box else
                                    "unstable for some operator of the box")))
    unproved = _mark_unproved(ax, result)
    if unproved is not None:
        handles.append(unproved)
    if handles:
        # below the axes: inside, it hides the paper's point or the boundary
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13),
                  ncol=2, fontsize="small", frameon=False)
    return dict(ax=ax, mesh=mesh, colorbar=cbar, boundary=lines, paper=paper,
                unproved=unproved)


def _mark_unproved(ax, result):
    """Small dark-grey crosses on the cells whose verdict is not proved
    (:attr:`analysis.gainmap.GainMap.proved`); returns the artist (for the
    legend, labelled with the count) or None when every cell is proved."""
    proved = getattr(result, "proved", None)
    if proved is None:
        return None
    iy, ix = np.nonzero(~np.asarray(proved))
    if not iy.size:
        return None
    ny, nx = np.shape(proved)
    # about a third of a cell wide on a 6.4 in figure, at least 1.5 pt
    size = float(np.clip(120.0 / max(nx, ny), 1.5, 6.0))
    (art,) = ax.plot(np.asarray(result.x)[ix], np.asarray(result.y)[iy], ls="none",
                     marker="x", ms=size, mew=max(0.4, size / 6.0), color="0.25",
                     rasterized=iy.size > 2000, zorder=1.5,  # under boundary and star
                     label=f"verdict not proved ({iy.size} of {ny * nx} cells)")
    return art


# --------------------------------------------------------------------------
# simulation results
# --------------------------------------------------------------------------
def _one_run(result, member, task, func):
    """The one run of ``result`` that ``func`` draws: the batch member
    ``member`` (required for a batch); ValueError when the result is not
    of ``task`` or is a batch without ``member``."""
    if result.task != task:
        raise ValueError(f"result.task={result.task!r}: {func} needs {task!r}")
    r = result if member is None else result.member(member)
    if r.batch_shape:
        raise ValueError("pass member= to plot one member of a batch")
    return r


def plot_rcm_views(result, axes=None, *, member=None, label=None, reference=True):
    """Top (x-y) and side (x-z) views of the RCM tool tip (Figs. 2-5).

    Parameters
    ----------
    result : SimulationResult
        An RCM result.
    axes : pair of matplotlib Axes, optional
        Created (one figure, two panels) when omitted.
    member : index, optional
        The batch member to draw (required for a batch).
    label : str, optional
        Legend label of the trajectory.
    reference : bool
        Draw the reference cone's circle.

    Returns
    -------
    list of matplotlib artists
    """
    r = _one_run(result, member, "rcm", "plot_rcm_views")
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(1, 2, figsize=(9, 4.2))
    top, side = axes
    p = r.tool
    arts = []
    arts += top.plot(p[:, 0], p[:, 1], lw=0.8, label=label)
    arts += side.plot(p[:, 0], p[:, 2], lw=0.8, label=label)
    if reference:
        g = r.options["geometry"].half_angle
        a = np.linspace(0, 2 * np.pi, 361)
        arts += top.plot(np.sin(g) * np.cos(a), np.sin(g) * np.sin(a), "k--",
                         lw=0.7, label="reference cone")
        arts += side.plot([-np.sin(g), np.sin(g)], [np.cos(g)] * 2, "k--", lw=0.7)
    top.set_aspect("equal")
    top.set_xlabel("x (tool lengths)")
    top.set_ylabel("y (tool lengths)")
    top.set_title("top view")
    side.set_xlabel("x (tool lengths)")
    side.set_ylabel("z (tool lengths)")
    side.set_title("side view")
    return arts


def plot_path(result, ax=None, *, member=None, label=None, reference=True):
    """Tool trajectory over the path (x-y, mm).

    Returns
    -------
    list of matplotlib artists
    """
    r = _one_run(result, member, "path", "plot_path")
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 4))
    arts = []
    if reference:
        geom = r.options["geometry"]
        s = np.linspace(geom.start, geom.end, 1000)
        x, y = geom.point(s)
        arts += ax.plot(1e3 * x, 1e3 * y, "k--", lw=0.7, label="path")
    arts += ax.plot(1e3 * r.states[:, 0], 1e3 * r.states[:, 1], lw=0.8, label=label)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal")
    return arts


