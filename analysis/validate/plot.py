"""Figures of the validation and of the ``k_d`` gap explanation.

:func:`plot_validation` draws a :class:`~analysis.validate.ValidationResult`,
:func:`plot_kd_gap` a :class:`~analysis.validate.KdGapExplanation`; both take
axes and return the artists drawn (matplotlib is imported only when no axes
are given).
"""

from __future__ import annotations

import math

import numpy as np

from .._common import _g_from_kd
from .results import VALIDATION_TARGET

__all__ = ["plot_validation", "plot_kd_gap", "format_down"]


def format_down(x, digits=4):
    """``x`` to ``digits`` significant digits, rounded down (``'g'`` style).

    For a figure label of a stable set's upper end, a boundary or a margin:
    rounded to nearest (``f"{x:.4g}"``) it can read above the exact value
    (0.9966777838 as 0.9967), which claims more than is proved.
    :func:`analysis.stability.results.format_end` of an upper end.

    Parameters
    ----------
    x : float
    digits : int, optional
        Significant digits (>= 1).

    Returns
    -------
    str
        The largest number of ``digits`` significant digits at or below
        ``x`` (non-finite values and 0 as ``format(x, "g")``).

    Examples
    --------
    >>> format_down(0.9966777837869283), format_down(0.19340399), format_down(300.0039)
    ('0.9966', '0.1934', '300')
    """
    from ..stability.results import format_end

    return format_end(x, f".{digits}g", "hi")


_STYLE = {("path", "perfect"): ("o", "C0"), ("path", "human"): ("s", "C1"),
          ("rcm", "perfect"): ("^", "C2"), ("rcm", "human"): ("D", "C3")}


def _shown_disagreement(c):
    """The disagreement to plot: a bracket-midpoint estimate is only known to
    half its bracket (it can coincide with the linear value)."""
    rel = c.rel_disagreement
    if c.estimate == "midpoint" and all(math.isfinite(b) for b in c.bracket):
        rel = max(rel, 0.5 * (c.bracket[1] - c.bracket[0]) / c.linear_boundary)
    return rel


def plot_validation(result, axes=None):
    """Simulated against linear boundaries, identity line and the 2 % band.

    Parameters
    ----------
    result : ValidationResult
    axes : sequence of three matplotlib Axes, optional
        (1) ``k_d`` simulated against linear, with the identity line and the
        +/- 2 % band; (2) canonical simulator: the relative disagreement per
        case against the linear boundary (log scale), the 2 % target dashed;
        full simulator: the signed shift ``ln(g_sim / g*)`` (symmetric log
        scale; positive: the simulator is more stable, the linear bound
        conservative), the +/- 2 % lines dashed; (3) cone cases: the
        residual in ``g`` against the linear model (which has the rotating
        error frame when :func:`linear_model_rotates`) against the rotation
        angle ``Delta`` of the error frame, with ``1/cos(Delta) - 1``, the
        shift a one-dimensional (non-rotating) model would miss.  Created
        (one figure) when omitted.

    Returns
    -------
    list of matplotlib artists
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    ax, bx, cx = axes
    arts = []
    signed = result.model == "full"
    x = np.linspace(0.0, 1.0, 201)
    arts.append(ax.fill_between(x, x * (1 - VALIDATION_TARGET), x * (1 + VALIDATION_TARGET),
                                color="0.85", label=r"$\pm$2 % band"))
    arts += ax.plot(x, x, "k-", lw=0.7, label="identity")
    for (task, user), (mk, col) in _STYLE.items():
        every = [c for c in result.cases if (c.case.task, c.case.user) == (task, user)]
        if not every:
            continue
        # unresolved cases (full simulator, flat envelope): hollow markers,
        # and left out of the rotating-frame panel
        unres = [c for c in every if not c.resolved]
        sel = [c for c in every if c.resolved]
        kl = np.array([c.linear_boundary for c in sel])
        ks = np.array([c.simulated_boundary for c in sel])
        rel = np.array([_shown_disagreement(c) for c in sel])
        arts.append(ax.scatter(kl, ks, marker=mk, s=16, color=col, label=f"{task}/{user}"))
        if signed:
            yb, hb = _signed_shift(sel)
            if np.any(hb > 0):
                arts.append(bx.errorbar(kl[hb > 0], yb[hb > 0], yerr=hb[hb > 0], fmt="none",
                                        ecolor=col, elinewidth=0.5, alpha=0.35))
        else:
            yb = np.maximum(rel, 1e-12)
        arts.append(bx.scatter(kl, yb, marker=mk, s=16, color=col, label=f"{task}/{user}"))
        if unres:
            ku = np.array([c.linear_boundary for c in unres])
            arts.append(ax.scatter(ku, [c.simulated_boundary for c in unres], marker=mk,
                                   s=16, facecolors="none", edgecolors=col,
                                   label=f"{task}/{user} unresolved"))
            yu = (_signed_shift(unres)[0] if signed else
                  np.maximum([_shown_disagreement(c) for c in unres], 1e-12))
            arts.append(bx.scatter(ku, yu, marker=mk, s=16,
                                   facecolors="none", edgecolors=col))
        if task == "rcm":
            dl = np.array([c.rotation_angle for c in sel])
            rg = np.array([c.rel_disagreement_g for c in sel])
            rr = np.array([c.rel_disagreement_rotated for c in sel])
            arts.append(cx.scatter(dl, np.maximum(rg, 1e-12), marker=mk, s=20, color=col,
                                   label=f"{user}: vs linear (g)"))
            if np.any(np.isfinite(rr)):
                arts.append(cx.scatter(dl, np.maximum(rr, 1e-12), marker=mk, s=20,
                                       facecolors="none", edgecolors=col,
                                       label=f"{user}: vs cos-scaled linear (k_d)"))
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"linear boundary $k_d^*$ (exact)")
    ax.set_ylabel(r"simulated boundary $k_d$")
    fin = [c for c in result.cases if math.isfinite(c.rel_disagreement) and c.resolved]
    n_unres = sum(not c.resolved for c in result.cases)
    n_none = sum(not math.isfinite(c.rel_disagreement) for c in result.cases)
    worst = max(fin, key=lambda c: c.rel_disagreement, default=None)
    where = ""
    if worst is not None and signed:
        side = ("simulator more stable" if worst.simulated_boundary > worst.linear_boundary
                else "simulator less stable")
        where = f" ({worst.case.task}/{worst.case.user}, {side})"
    ax.set_title(f"{result.model} simulator: {len(result.cases)} cases"
                 + (f", {n_none} without a transition" if n_none else "")
                 + (f", {n_unres} unresolved (hollow)" if n_unres else "")
                 + "\nmax rel. disagreement (resolved) "
                 + (f"{worst.rel_disagreement:.2e}" if worst is not None else "nan")
                 + ("\n" if where else "") + where.strip(" ()"),
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    bx.set_xlim(0, 1)
    bx.set_xlabel(r"linear boundary $k_d^*$")
    if signed:
        for sgn in (1, -1):
            arts += bx.plot([0, 1], [sgn * VALIDATION_TARGET] * 2, "k--", lw=0.8)
            # between the path cases (k_d* <= 0.52) and the cone's (>= 0.83)
            arts.append(bx.text(0.555, sgn * VALIDATION_TARGET * 1.15,
                                f"{sgn * 2:+d} % (canonical target)", fontsize=7,
                                va="bottom" if sgn > 0 else "top"))
        arts += bx.plot([0, 1], [0, 0], "k-", lw=0.5)
        bx.set_yscale("symlog", linthresh=1e-3)
        bx.set_ylabel(r"$\ln(g_{sim} / g^*)$  (> 0: linear bound conservative)")
        bx.set_title("signed shift per case (markers as on the left;\nbars: the half "
                     "bracket of a bracket-midpoint estimate)", fontsize=9)
    else:
        arts += bx.plot([0, 1], [VALIDATION_TARGET] * 2, "k--", lw=0.8, label="2 % target")
        bx.set_yscale("log")
        bx.set_ylabel(r"$|k_{sim} - k_{lin}| / k_{lin}$")
        bx.set_title("relative disagreement per case (bracket-midpoint estimates: "
                     "their half bracket)", fontsize=9)
        # above the points: at the lower left it covered the path cases
        # near 1e-9
        bx.legend(fontsize=8, loc="upper left")
    d = np.geomspace(1e-3, 0.5, 100)
    arts += cx.plot(d, 1.0 / np.cos(d) - 1.0, "k-", lw=0.8,
                    label=r"$1/\cos\Delta - 1$: the shift a non-rotating model misses")
    arts += cx.plot(d, np.full_like(d, VALIDATION_TARGET), "k--", lw=0.8, label="2 % target")
    cx.set_xscale("log")
    cx.set_yscale("log")
    cx.set_xlabel(r"cone: error-frame turn $\Delta = cFT(d + LN + N/2)$ (rad)")
    cx.set_ylabel(r"$|g_{sim} - g^*| / g^*$")
    cx.set_title("cone: residual against the linear model" + (
        "\n(which has the rotating error frame)" if result.linear_model_rotates
        else "\n(without the rotating error frame)"), fontsize=10)
    # off the cases: the canonical run's cone residuals reach 5e-10 (lower
    # right covered them), the full run's operator cases sit at 2-3e-2 on
    # the left (upper left covers them); loc="best" chose the lower right
    cx.legend(fontsize=7, loc="lower right" if signed else "upper left")
    return arts


def _signed_shift(cases):
    """``ln(g_sim / g*)`` per case and the half bracket of a bracket-midpoint
    estimate (0 for an interpolated one)."""
    v, hb = [], []
    for c in cases:
        v.append(math.log(float(_g_from_kd(c.simulated_boundary))
                          / float(_g_from_kd(c.linear_boundary))))
        h = 0.0
        if c.estimate == "midpoint" and all(math.isfinite(b) for b in c.bracket):
            h = 0.5 * math.log(float(_g_from_kd(c.bracket[1]))
                               / float(_g_from_kd(c.bracket[0])))
        hb.append(h)
    return np.array(v), np.array(hb)


def plot_kd_gap(expl, axes=None, *, split=None):
    """Bar chart of a :class:`KdGapExplanation` and its cumulative chain.

    Parameters
    ----------
    expl : KdGapExplanation
    axes : pair of matplotlib Axes, optional
        Left: the unit-invariant split when ``split`` is given (green, on
        top: ``ln a*`` against ``-ln b``), then ``ln(g*/g*_base)`` of the
        groups (orange) and of each keyword replaced one at a time (grey:
        not unit-invariant), the total dashed.  Right: the stable limit
        ``k_d*`` along the cumulative chain (logit scale).
    split : analysis.paper_readings.GapSplit, optional
        :func:`analysis.paper_readings.kd_gap_split` of the same designs.

    Returns
    -------
    list of matplotlib artists
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    ax, bx = axes
    arts = []
    rows = []   # (label, value, colour, note)
    if split is not None:
        rows += [("a*: timing, operator", split.log_a_ratio, "C2",
                  f"a* {format_down(split.a_star[0])} -> {format_down(split.a_star[1])} /s"),
                 ("1/b: gain per unit g", -split.log_b_ratio, "C2",
                  f"b {split.b[0]:.4g} -> {split.b[1]:.4g} /s (u in px: assumed)")]
    # the ends k_d* (and a*) rounded down, the side "stable up to" is true on
    rows += [(f"[{st.name}]", st.log_ratio, "C1", f"k_d* = {format_down(st.kd_star)}")
             for st in expl.grouped]
    rows += [(st.name, st.log_ratio, "0.6", f"k_d* = {format_down(st.kd_star)}")
             for st in expl.one_at_a_time]
    y = np.arange(len(rows))[::-1]
    vals = [v if math.isfinite(v) else 0.0 for _, v, _, _ in rows]
    arts.append(ax.barh(y, vals, color=[c for _, _, c, _ in rows]))
    for yi, (_, _, _, note), v in zip(y, rows, vals):
        # on a white ground above the dashed total line, which crossed them
        arts.append(ax.annotate(note, (max(v, 0.0), yi), xytext=(3, 0),
                                textcoords="offset points", va="center", ha="left",
                                fontsize=7, zorder=3,
                                bbox=dict(boxstyle="square,pad=0.1", fc="white",
                                          ec="none", alpha=0.85)))
    arts.append(ax.axvline(expl.total_log_ratio, color="k", ls="--", lw=0.8,
                           label=f"total ln(g*_target/g*_base) = {expl.total_log_ratio:.2f}"))
    arts.append(ax.axvline(0.0, color="k", lw=0.5))
    lo, hi = min(vals + [0.0]), max(vals + [expl.total_log_ratio])
    ax.set_xlim(lo - 0.05 * (hi - lo), hi + 0.45 * (hi - lo))  # room for the notes
    ax.set_yticks(y)
    ax.set_yticklabels([r[0] for r in rows], fontsize=8)
    ax.set_xlabel(r"$\ln(g^*/g^*_{base})$, $g = k_d/(1-k_d)$")
    (bt, bu), (tt, tu) = expl.base, expl.target
    ax.set_title(f"{bt}/{bu} -> {tt}/{tu}\n" + (
        "green: unit-invariant split; orange: [groups]; grey: one keyword at a time "
        "(not unit-invariant)" if split is not None else
        "orange: [groups]; grey: one keyword at a time (not unit-invariant)"), fontsize=8)
    ax.legend(fontsize=7, loc="center right")
    kd = [expl.base_step.kd_star] + [st.kd_star for st in expl.chain]
    lab = [f"{bt}/{bu}"] + ["+ " + st.name for st in expl.chain]
    x = np.arange(len(kd))
    arts += bx.plot(x, kd, "o-", color="C2")
    for xi, k in zip(x, kd):
        arts.append(bx.annotate(format_down(k), (xi, k), xytext=(4, -10),
                                textcoords="offset points", fontsize=8))
    bx.set_yscale("logit")
    bx.yaxis.set_major_locator(FixedLocator([0.1, 0.2, 0.5, 0.8, 0.9, 0.99, 0.999]))
    bx.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    bx.yaxis.set_minor_formatter(NullFormatter())
    bx.set_xticks(x)
    bx.set_xticklabels(lab, fontsize=8, rotation=20)
    bx.set_ylabel(r"stable limit $k_d^*$ (logit scale)")
    bx.set_title("cumulative replacement (exact linear boundary)", fontsize=9)
    return arts
