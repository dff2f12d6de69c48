r"""Figures of the analyses (compute functions return data; plots take ``ax=``).

:func:`plot_gain_map` draws a :class:`analysis.gainmap.GainMap`.
matplotlib is imported inside the functions, never at module import.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_gain_map"]

_LABELS = {
    "k_d": r"$k_d$", "force": "force $F$", "c_tau": r"$c_\tau$",
    "servo_period": "servo period $T$", "servo_delay": "servo delay",
    "sensor_latency": "sensor latency", "human_gain": "human gain $K_h$",
    "human_delay": "human delay",
}


def plot_gain_map(result, ax=None, quantity="convergence_time_s"):
    """Draw a gain map: colour mesh, colour bar, boundary and paper point.

    Parameters
    ----------
    result : GainMap
    ax : matplotlib.axes.Axes, optional
        Default: a new figure.
    quantity : {"convergence_time_s", "spectral_radius"}
        Colour of the stable cells (log scale for the convergence time);
        unstable cells are grey.

    Returns
    -------
    dict
        ``mesh``, ``colorbar``, ``boundary`` (list of Line2D), ``paper``
        (Line2D or None) and ``ax``.
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from .gainmap import _DOMAIN

    if quantity not in ("convergence_time_s", "spectral_radius"):
        raise ValueError(
            f"quantity={quantity!r} is not one of 'convergence_time_s', 'spectral_radius'"
        )
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.8))
    vals = np.array(getattr(result, quantity), dtype=float)
    unstable = ~result.stable
    if quantity == "convergence_time_s":
        vals = np.ma.masked_where(unstable | (vals <= 0), vals)
        finite = vals.compressed()
        norm = LogNorm(vmin=finite.min(), vmax=finite.max()) if finite.size and \
            finite.min() < finite.max() else None
        label = "convergence time $t_{100}$ (s)"
    else:
        vals = np.ma.masked_where(unstable, vals)
        norm = None
        label = r"spectral radius $\rho$ (per step)"
    ax.set_facecolor("0.8")
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
    mesh = ax.pcolormesh(result.x, result.y, vals, shading="nearest", cmap=cmap, norm=norm)
    cbar = ax.figure.colorbar(mesh, ax=ax, label=label)
    lines = []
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
                                label="exact stability boundary" if not lines else None)
                lines.append(ln)
    px, py = result.paper_point
    paper = None
    if result.x[0] <= px <= result.x[-1] and result.y[0] <= py <= result.y[-1]:
        (paper,) = ax.plot([px], [py], marker="*", ms=14, color="white", mec="black",
                           ls="none", label="paper design")
    ax.set_xlabel(f"{_LABELS[result.x_name]} ({result.x_unit})")
    ax.set_ylabel(f"{_LABELS[result.y_name]} ({result.y_unit})")
    ax.set_title(f"{result.task} task, {result.user} user")
    if lines or paper is not None:
        ax.legend(loc="best", fontsize="small", framealpha=0.7)
    return dict(ax=ax, mesh=mesh, colorbar=cbar, boundary=lines, paper=paper)
