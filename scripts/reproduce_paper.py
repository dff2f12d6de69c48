#!/usr/bin/env python
"""Regenerate the paper's Figures 2-5 and Tables I-II (default out/paper_figs/).

Runs the simulator (models.simulate) on the documented defaults - one
parameter set for every run - and writes, atomically:

* fig2.png .. fig5.png: RCM tool tip, top and side views (open/closed loop,
  autonomous/cooperative);
* rcm_error.png: the cone-angle error of those runs against time, also from
  a 2 deg initial offset;
* table1.csv, table2.csv: the path task in cooperative mode, c_tau in
  {0, 0.3, 0.6}, three seeded trials each (open loop; closed loop k_d=0.08);
* path_error.png: the path error of the first trial of each cell;
* the section "## Reproduction of the paper's figures and tables" of
  paper_figs/README.md (other sections of that file are kept).

The default folder ``out/paper_figs`` is outside the tracked tree;
``--out paper_figs`` regenerates the tracked copy.  ``--json`` prints one
JSON object on stdout: ``out``, ``files``, ``seconds``, and ``tables``
(``table1``, ``table2``: per c_tau ours and the paper's time and error
mean and std).  Exit status 0 when everything was written, 2 for bad
options.

Usage: python scripts/reproduce_paper.py [--out DIR] [--json] [--no-progress]
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import csv
import io
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

import numpy as np  # noqa: E402

from analysis._cli import (  # noqa: E402
    Parser, add_progress_option, out_or_exit, progress_wanted, exit_main)
from analysis.io import OutputSet, atomic_write_bytes, atomic_write_text  # noqa: E402
from analysis.mapfiles import _no_layout_engine  # noqa: E402
from analysis.paper_readings import PAPER_TABLES, error_readings  # noqa: E402
from analysis.plotting import plot_rcm_views  # noqa: E402
from models.params import PAPER_KD, PIXEL_AREA, paper_design  # noqa: E402
from models.simulate import paper_path_trials, paper_rcm_runs  # noqa: E402
from models.tasks import SinePath  # noqa: E402
from models.users import HumanModel  # noqa: E402

SECTION = "## Reproduction of the paper's figures and tables"

# The paper's Tables I and II (section V): c_tau, time mean, time std,
# error mean, error std ("pixels"; 1 pixel = 0.002 mm^2).
PAPER_TABLE = PAPER_TABLES
COLUMNS = ("c_tau", "time_mean_s", "time_std_s", "error_mean_px", "error_std_px")


#: The files of one run, committed together (manifest
#: ``reproduce_paper.manifest.json`` last; see analysis.io.OutputSet).
FILES = ("fig2.png", "fig3.png", "fig4.png", "fig5.png", "rcm_error.png",
         "path_error.png", "table1.csv", "table2.csv", "README.md")


def _write_table(path, table):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for i in range(len(table["c_tau"])):
        w.writerow([f"{table['c_tau'][i]:g}", f"{table['time_mean_s'][i]:.3f}",
                    f"{table['time_std_s'][i]:.3f}",
                    f"{table['error_mean_px'][i]:.1f}",
                    f"{table['error_std_px'][i]:.1f}"])
    atomic_write_bytes(path, buf.getvalue().encode())


def _rcm_figures(outputs, runs, plt):
    titles = {
        "fig2": "Fig. 2: open loop (k_d = 0), autonomous",
        "fig3": "Fig. 3: open loop (k_d = 0), cooperative",
        "fig4": f"Fig. 4: closed loop (k_d = {PAPER_KD['perfect']}), autonomous",
        "fig5": f"Fig. 5: closed loop (k_d = {PAPER_KD['human']}), cooperative",
    }
    for name, r in runs.items():
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
        plot_rcm_views(r, axes, label="tool tip")
        g = r.options["geometry"].half_angle
        # each figure's own side-view range (a shared one leaves Figs. 3-5's
        # 0.05-0.17 deg errors in a hairline), with the cone-angle error in
        # degrees on the right: z = cos(gamma + e) ~ cos(gamma) - sin(gamma) e
        z = np.append(r.tool[:, 2], math.cos(g))
        pad = 0.15 * max(float(z.max() - z.min()), 1e-6)
        axes[1].set_ylim(float(z.min()) - pad, float(z.max()) + pad)
        sg, cg = math.sin(g), math.cos(g)
        sec = axes[1].secondary_yaxis(
            "right", functions=(lambda zz: np.degrees((cg - zz) / sg),
                                lambda ee: cg - sg * np.radians(ee)))
        sec.set_ylabel("cone-angle error (deg, + outwards)")
        axes[1].set_title("side view (z range fitted to this run)")
        axes[0].legend(loc="lower left", fontsize=8)
        m = r.metrics
        fig.suptitle(f"{titles[name]}: {float(m['revolutions']):.0f} revolutions,"
                     f" final cone-angle error "
                     f"{math.degrees(float(m['final_error'])):.3f} deg")
        fig.tight_layout()
        _no_layout_engine(fig)
        outputs.savefig(f"{name}.png", fig, dpi=120)
        plt.close(fig)


def _rcm_error_figure(outputs, runs, offset_runs, plt):
    fig, ax = plt.subplots(figsize=(8, 4.5))
    labels = {"fig2": "open loop, autonomous", "fig3": "open loop, cooperative",
              "fig4": "closed loop, autonomous", "fig5": "closed loop, cooperative"}
    for (name, r), col in zip(runs.items(), ("C0", "C1", "C2", "C3")):
        ax.plot(r.time, np.degrees(r.errors), col, lw=1.0,
                label=f"{labels[name]} ({name})")
        ro = offset_runs[name]
        ax.plot(ro.time, np.degrees(ro.errors), col + "--", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("cone-angle error (deg, + outwards)")
    ax.set_title("RCM task: from the cone (solid) and from a 2 deg offset (dashed)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _no_layout_engine(fig)
    outputs.savefig("rcm_error.png", fig, dpi=120)
    plt.close(fig)


def _path_error_figure(outputs, batches, plt):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, (kd, r) in zip(axes, batches.items()):
        for i, ct in enumerate(r.params["c_tau"][:, 0]):
            ax.semilogy(r.time, np.maximum(np.abs(r.errors[:, i, 0]) * 1e3, 1e-6),
                        lw=0.8, label=f"c_tau = {ct:g}")
        ax.set_xlabel("time (s)")
        ax.set_title(f"{'open loop' if kd == 0 else f'closed loop, k_d = {kd:g}'}"
                     " (trial 1)")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("|distance to the path| (mm)")
    fig.suptitle("Path task, cooperative: tool distance from the sine path")
    fig.tight_layout()
    _no_layout_engine(fig)
    outputs.savefig("path_error.png", fig, dpi=120)
    plt.close(fig)


def _fmt_table(num, ours):
    rd = error_readings(num, ours["distance_mean_m"])
    rows = ["| c_tau | paper time (s) | ours time (s) | paper error (px) | "
            "ours area (px) | paper mean distance (mm), area reading | "
            "paper mean distance (mm), per-frame reading | ours mean distance (mm) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for i, p in enumerate(PAPER_TABLE[num]):
        rows.append(
            f"| {p[0]:g} | {p[1]:.3f} +- {p[2]:.3f} | "
            f"{ours['time_mean_s'][i]:.3f} +- {ours['time_std_s'][i]:.3f} | "
            f"{p[3]:.1f} +- {p[4]:.1f} | "
            f"{ours['error_mean_px'][i]:.1f} +- {ours['error_std_px'][i]:.1f} | "
            f"{rd.area_distance_m[i] * 1e3:.5f} | {rd.frame_sum_distance_m[i] * 1e3:.4f} | "
            f"{ours['distance_mean_m'][i] * 1e3:.4f} |")
    return "\n".join(rows)


def _yes(flag):
    return "**reproduced**" if flag else "**not reproduced**"


def _section(t1, t2, s1, s2, runs, offset_runs):
    pd_path = paper_design("path", "human")
    pd_rcm = paper_design("rcm", "human")
    h = HumanModel()
    path = SinePath()
    arc = float(path.arc_length(path.start, path.end))
    rm = {k: r.metrics for k, r in runs.items()}
    deg = math.degrees
    f_spiral = bool(np.all(np.diff(runs["fig2"].errors) >= -1e-12)
                    and runs["fig2"].errors[-1] > 0)
    f_conv = all(float(offset_runs[k].metrics["final_error"])
                 < 0.2 * float(offset_runs[k].params["initial_error"])
                 for k in ("fig4", "fig5"))
    f_coop = float(rm["fig3"]["mean_error"]) < float(rm["fig2"]["mean_error"])
    e1, e2 = t1["error_mean_px"], t2["error_mean_px"]
    f_t1 = int(np.argmax(e1)) == 0
    f_below = bool(np.all(e2 < e1))
    f_grow = bool(np.all(np.diff(e2) > 0))
    f_t1_flat = abs(e1[1] - e1[2]) < 0.25 * e1[1]
    all_done = bool(t1["completed"].all() and t2["completed"].all()
                    and not t1["diverged"].any() and not t2["diverged"].any())
    # the cooperative cone's two loops (eq. 11 linearised) and the arm's own
    from analysis.full_model import arm_admittance_radius

    g5 = PAPER_KD["human"] / (1 - PAPER_KD["human"])
    a5 = pd_rcm["c"] * (1 - pd_rcm["c_tau"]) * pd_rcm["force"] * g5
    h5 = pd_rcm["c"] * pd_rcm["c_tau"] * pd_rcm["human_gain"]
    arm_rho = arm_admittance_radius("rcm")
    m3, m4, m5 = (deg(float(rm[k]["mean_error"])) for k in ("fig3", "fig4", "fig5"))
    m2 = deg(float(rm["fig2"]["mean_error"]))
    f_fig5 = m5 < 0.5 * m3   # "much more accurate" read as at least a halving
    arm_note = (
        "The cooperative cone runs have no arm impedance: with the documented "
        "arm (van Beek et al. 2015: 0.554 kg, 6.45 N s/m, 135 N/m, lever arm "
        f"0.1 m) the arm's own loop through c c_tau has spectral radius "
        f"{arm_rho:.3f} at c = {pd_rcm['c']:g} rad/(N m s), so no k_d is "
        "stable (linear model and simulator alike, see the stability section); "
        "the cooperative cone results hold for an operator whose arm does not "
        "load the handle, or with a filtered force or a lower c.")
    rd1 = error_readings(1, t1["distance_mean_m"])
    rd2 = error_readings(2, t2["distance_mean_m"])
    lines = [
        SECTION,
        "",
        "Regenerated by `python scripts/reproduce_paper.py --out paper_figs` "
        "(under a minute): `fig2.png` .. `fig5.png`, "
        "`table1.csv`, `table2.csv`, and the supporting `rcm_error.png` and "
        "`path_error.png`.  Every run uses the same documented parameter set "
        "(`models.params.paper_design` and the defaults of `models.users."
        "HumanModel`); nothing is tuned per figure or per table cell.",
        "",
        "### Set-up",
        "",
        f"* Robot: kinematic, velocity controlled, servo period "
        f"{pd_path['servo_period'] * 1e3:.2f} ms (300 Hz), one tick of servo "
        "delay.",
        f"* RCM task (section IV): cone half-angle 30 deg about base z, "
        f"admittance c = {pd_rcm['c']:g} rad/(N m s), push "
        f"{pd_rcm['force']:g} N m (1 rad/s about the axis), encoders read "
        "every tick; the angular velocity goes to the joints through the "
        "x-y-z Euler Jacobian and the joint rates are held over each tick "
        "(forward Euler in joint space).  Autonomous: c_tau = 0 (our reading "
        "of \"the compliance is set to zero\" in section IV; for the perfect "
        "user it only matters in closed loop); cooperative: "
        f"c_tau = {pd_rcm['c_tau']:g} (with c_tau = 0 the operator could not "
        "correct at all, yet the paper reports that the user acts as an "
        "error servo).  5 revolutions starting on the cone.",
        f"* Path task (section V): y = 35 mm sin(2 pi x / 70 mm) from x = 0 to "
        f"x = 70 mm ({arc * 1e3:.1f} mm of arc; the paper does not give its "
        f"start and end points), c = {pd_path['c'] * 1e3:g} mm/(N s), push "
        f"{pd_path['force']:g} N (8 mm/s), camera at 30 Hz with sample-and-hold "
        "and one frame of latency, error measured in pixels "
        f"({1 / math.sqrt(PIXEL_AREA):.1f} px/m).",
        f"* Operator (cooperative mode): corrective gain "
        f"{pd_path['human_gain']:g} N/m (path) and {pd_rcm['human_gain']:g} "
        f"N m/rad (cone) on the error seen {pd_path['human_delay']:g} s "
        "earlier (visuomotor delay) on the 30 Hz display (the encoder reading "
        "for the cone), push along the displayed preferred direction with "
        f"{h.push_variation:.0%} slow (0.1-1 Hz) variation, physiological "
        f"tremor of {h.tremor:.0%} of the push at 8-12 Hz; no arm impedance, "
        "no force-sensor noise (both available in `HumanModel`).  Trials "
        "differ by their seed (tremor frequency and phases, push variation).",
        "* Error \"in pixels\" (Tables I-II, \"1 pixel = 0.002 mm^2\"): the paper "
        "does not define it, and two readings fit its words.  (A) an area: the "
        "area between the tool trajectory and the path from the start to the end "
        "point, int |e| ds, in units of the pixel area 0.002 mm^2 (mean distance "
        "= area / arc length); (B) a per-frame sum: the tool's pixel distance "
        "from the path summed over the 30 Hz frames (mean distance = px x "
        f"{math.sqrt(PIXEL_AREA) * 1e3:.4f} mm / (30 /s x the paper's time)).  "
        "Our \"area (px)\" columns are reading A; the tables give the paper's "
        "mean distance under both readings beside ours.  Times are from the start "
        "to the end point (the camera-measured closest point passing x = 70 mm).  "
        "Standard deviations are over the three trials (ddof = 1).  "
        + ("Every trial reached the end point and none diverged."
           if all_done else "NOTE: some trials did not reach the end point "
           "or diverged (see the tables' `completed`/`diverged`)."),
        "",
        "### Table I: open-loop fixture (k_d = 0), cooperative",
        "",
        _fmt_table(1, t1),
        "",
        "### Table II: closed-loop fixture (k_d = 0.08), cooperative",
        "",
        _fmt_table(2, t2),
        "",
        "### Figures 2-5: RCM task, tool tip (unit tool length)",
        "",
        "| figure | mode | fixture | mean error (deg) | final error (deg) |",
        "| --- | --- | --- | --- | --- |",
    ]
    modes = {"fig2": ("autonomous", "open loop"), "fig3": ("cooperative", "open loop"),
             "fig4": ("autonomous", f"closed loop, k_d = {PAPER_KD['perfect']}"),
             "fig5": ("cooperative", f"closed loop, k_d = {PAPER_KD['human']}")}
    for k, (mode, fx) in modes.items():
        lines.append(f"| `{k}.png` | {mode} | {fx} | "
                     f"{deg(float(rm[k]['mean_error'])):.3f} | "
                     f"{deg(float(rm[k]['final_error'])):.3f} |")
    lines += [
        "",
        "![Fig. 2](fig2.png)",
        "![Fig. 3](fig3.png)",
        "![Fig. 4](fig4.png)",
        "![Fig. 5](fig5.png)",
        "![RCM error](rcm_error.png)",
        "![Path error](path_error.png)",
        "",
        "### The paper's findings",
        "",
        f"1. Open loop spirals outward (Fig. 2): {_yes(f_spiral)}.  The "
        "cone-angle error of the autonomous open-loop run grows steadily, "
        f"outwards, to {deg(float(rm['fig2']['final_error'])):.2f} deg after 5 "
        "revolutions.  The cause in the model is the one the paper names, "
        "the joint-space implementation: the commanded rotation about base z "
        "is converted to joint rates through the Euler Jacobian and held "
        "over each servo tick, which is a forward-Euler step in joint space; "
        "its second-order error always points off the cone, outwards, by "
        "about 0.3 deg per revolution at 1 rad/s and 300 Hz.  With the exact "
        "rotation held instead (`joint_hold=\"twist\"`) the drift vanishes "
        "(tested).",
        f"2. Closed loop converges (Figs. 4-5): {_yes(f_conv)} in the sense that "
        "from the cone the closed loop holds the error at the small offset where "
        "its correction balances the drift "
        f"({deg(float(rm['fig4']['final_error'])):.3f} deg autonomous, "
        f"{deg(float(rm['fig5']['final_error'])):.3f} deg cooperative), and from a "
        "2 deg offset (dashed lines of `rcm_error.png`) both closed loops "
        "return to it, the autonomous one in about a second "
        "(loop gain c (1 - c_tau) F k_d / (1 - k_d) = 1 /s).  The paper's "
        "\"much more accurate guidance\" is reproduced for Fig. 4 "
        f"(mean error {m4:.3f} deg against {m2:.3f} deg in open loop, "
        f"{m2 / m4:.0f} times smaller) and "
        + ("also" if f_fig5 else "only weakly") + " for Fig. 5: "
        f"{m5:.3f} deg against {m3:.3f} deg for the cooperative open loop "
        f"(Fig. 3), {100 * (1 - m5 / m3):.0f} % smaller.  The reason is in "
        "the model: at k_d = 0.08 the fixture's loop gain c (1 - c_tau) F g "
        f"is {a5:.3f} /s, a fifth of the operator's c c_tau K_h = {h5:.2f} /s "
        "(our assumed operator gain), so the operator, not the fixture, sets "
        "the cooperative error.  A stronger cooperative fixture needs a larger "
        "k_d (stable up to 0.9977 in the linear model) or a weaker operator "
        "loop than we assume.  " + arm_note,
        f"3. Cooperative open loop beats autonomous open loop (Fig. 3 vs 2): "
        f"{_yes(f_coop)}.  Mean error {m3:.3f}"
        f" deg against {m2:.3f} deg: the "
        "operator's corrective torque, admitted through c_tau = 0.3, is an "
        f"error servo (loop gain c c_tau K_h = {h5:.2f} /s) that stops the spiral "
        "at a bounded offset (without arm impedance, as in item 2).",
        f"4. Table I has its largest error at c_tau = 0: {_yes(f_t1)}.  "
        f"{e1[0]:.0f} px against {e1[1]:.0f} and {e1[2]:.0f} px.  The linear "
        "model says why: the operator's corrective force enters the motion "
        "as c c_tau K_h e, so with c_tau = 0 (a hard fixture) it has no "
        "effect at all and nothing corrects the deviations - the paper's own "
        "explanation (\"having c_tau equal to zero makes it more difficult "
        "for the user to return back to the path\").  The deviations come "
        "from the camera: the preferred direction is the tangent measured on "
        "a held, one-frame-old image, which lags the tool at the crests "
        "(radius of curvature 3.55 mm, where the tangent turns at up to "
        "2.3 rad/s), so the open-loop fixture carries the tool off the "
        "path at every bend.",
        f"5. Table II errors are below Table I's {_yes(f_below)}, and grow with "
        f"c_tau: {_yes(f_grow)}.  The closed-loop fixture corrects at the rate "
        "a = c (1 - c_tau) F s k_d / (1 - k_d) (15.6, 10.9 and 6.2 /s for "
        "c_tau = 0, 0.3, 0.6 with the error in pixels), so the error it "
        "leaves grows as 1 / (1 - c_tau): our ratios are "
        f"1 : {e2[1] / e2[0]:.2f} : {e2[2] / e2[0]:.2f}, the paper's "
        f"1 : {89.774 / 59.069:.2f} : {176.55 / 59.069:.2f}, 1/(1 - c_tau) "
        "gives 1 : 1.43 : 2.5.",
        "",
        "### Where our numbers differ, and why",
        "",
        "* **Absolute error, under the two readings of the paper's pixels.**  "
        "Reading A (area): our mean distances are "
        f"{rd2.ratio_area.min():.0f}-{rd2.ratio_area.max():.0f} times the paper's "
        f"in closed loop and {rd1.ratio_area.min():.0f}-{rd1.ratio_area.max():.0f} "
        "times in open loop.  Reading B (per-frame sum): the paper's closed-loop "
        "mean distances are "
        + " / ".join(f"{x * 1e3:.4f}" for x in rd2.frame_sum_distance_m)
        + " mm against our "
        + " / ".join(f"{x * 1e3:.4f}" for x in t2["distance_mean_m"])
        + f" mm (ours {rd2.ratio_frame_sum.min():.2f}-{rd2.ratio_frame_sum.max():.2f}"
        " times the paper's), and the open-loop ones "
        + " / ".join(f"{x * 1e3:.4f}" for x in rd1.frame_sum_distance_m)
        + " mm against our "
        + " / ".join(f"{x * 1e3:.4f}" for x in t1["distance_mean_m"])
        + f" mm ({rd1.ratio_frame_sum.min():.1f}-{rd1.ratio_frame_sum.max():.1f}"
        " times).  So under reading B the closed loop agrees within "
        f"{100 * np.max(np.abs(1 - rd2.ratio_frame_sum)):.0f} % with "
        "the model's camera timing (30 Hz hold, one frame of latency) and the gap "
        "that remains is the open loop's; under reading A both are far off.  "
        "In the model the error is dominated by the camera.  As a sensitivity "
        "check (not the reproduction, and not used anywhere else) the same runs "
        "with the error sensed at the servo rate without latency give the table "
        "below.  Under reading A their closed-loop areas come close to the "
        "paper's, which would suggest that the real tracker's effective delay "
        "was shorter than the frame we assume, or that the experienced operator "
        "anticipated the bends (our operator follows the displayed tangent); "
        "under reading B they are "
        f"{np.min(rd2.frame_sum_distance_m / s2['distance_mean_m']):.1f}-"
        f"{np.max(rd2.frame_sum_distance_m / s2['distance_mean_m']):.1f}"
        " times below the paper's, and the frame of latency is the consistent "
        "assumption.  Which reading is right decides whether the paper's tracker "
        "was faster than one frame; the paper does not say.",
        "",
        "| c_tau | open loop, area (px) | closed loop, area (px) |",
        "| --- | --- | --- |",
    ]
    for i in range(3):
        lines.append(f"| {s1['c_tau'][i]:g} | {s1['error_mean_px'][i]:.0f} | "
                     f"{s2['error_mean_px'][i]:.0f} |")
    lines += [
        "",
        f"* **Table I, c_tau = 0.3 against 0.6** "
        f"({'similar' if f_t1_flat else 'not similar'} here: {e1[1]:.0f} and "
        f"{e1[2]:.0f} px; the paper has 288 and 289 px).  In our operator "
        "model the correction is c c_tau K_h e, twice as strong at 0.6 as at "
        "0.3, so the open-loop error roughly halves.  The paper's equal "
        "errors suggest its operator corrected with about the same effective "
        "gain c_tau K_h in both cells (pushing less hard against a softer "
        "fixture); with one operator model for every cell we do not "
        "reproduce that.",
        "* **Execution time.**  Ours is the arc length over the speed c F = "
        f"8 mm/s, {t1['time_mean_s'].min():.1f}-{t1['time_mean_s'].max():.1f} s"
        " in every cell, against 12-14 s in the paper, whose start and end "
        "points and operator speed are not given.  The paper's soft fixture "
        "(c_tau = 0.6) is slower by 1-2 s; in our model the operator pushes "
        "along the displayed tangent at the same force whatever c_tau, so "
        "the time does not depend on c_tau (the trials differ by 0.1 s "
        "through the push variation).",
        "* **Standard deviations** are smaller than the paper's: our trials "
        "differ only by their random tremor and push variation, while a "
        "real operator varies from trial to trial in speed, gain and "
        "strategy.",
        "",
    ]
    return "\n".join(lines)


def _with_section(old, text):
    """``old`` (README text or None) with our section replaced or appended."""
    if old is None:
        old = "# paper_figs: the paper's figures and tables, and our analysis\n\n"
    start = old.find(SECTION)
    if start < 0:
        return old.rstrip("\n") + "\n\n" + text
    nxt = old.find("\n## ", start + len(SECTION))
    tail = "" if nxt < 0 else old[nxt + 1:]
    return old[:start] + text + ("\n" + tail if tail else "")


def _replace_section(readme, text):
    """Replace (or append) our section of ``readme``, keeping every other section."""
    readme = Path(readme)
    old = readme.read_text(encoding="utf-8") if readme.exists() else None
    atomic_write_text(readme, _with_section(old, text))


#: Default output folder: outside the tracked tree (``--out paper_figs``
#: regenerates the tracked copy).
DEFAULT_OUT = os.path.join("out", "paper_figs")


def _summary(out, t1, t2, elapsed):
    """The ``--json`` object: files, time, our tables beside the paper's."""
    def rows(table, paper):
        return [dict({k: float(table[k][i]) for k in COLUMNS},
                     paper=dict(zip(COLUMNS, paper[i])))
                for i in range(len(table["c_tau"]))]

    return {"out": str(out), "files": list(FILES),
            "seconds": round(elapsed, 3),
            "tables": {"table1": rows(t1, PAPER_TABLE[1]),
                       "table2": rows(t2, PAPER_TABLE[2])}}


def main(argv=None):
    ap = Parser(prog="reproduce_paper.py", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=DEFAULT_OUT,
                    help=f"output folder (default {DEFAULT_OUT}, outside the tracked "
                         f"tree; --out paper_figs regenerates the tracked copy)")
    ap.add_argument("--json", action="store_true",
                    help="print one JSON object on stdout: out, files, seconds, "
                         "tables (ours beside the paper's)")
    add_progress_option(ap)
    a = ap.parse_args(argv)
    # checked (and created) before any work; the files are committed together
    outputs = out_or_exit(ap, OutputSet, a.out, "reproduce_paper", files=FILES)
    out = Path(a.out)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    progress = None if progress_wanted(a) else False
    t0 = time.perf_counter()
    with outputs:
        runs = paper_rcm_runs(revolutions=5.0, progress=progress)
        offset = paper_rcm_runs(revolutions=2.0, initial_error=math.radians(2.0),
                                progress=progress)
        r1, t1 = paper_path_trials(0.0, progress=progress)
        r2, t2 = paper_path_trials(PAPER_KD["human"], progress=progress)
        T = paper_design("path", "human")["servo_period"]
        _, s1 = paper_path_trials(0.0, sensor_period=T, sensor_latency=0.0,
                                  progress=progress)
        _, s2 = paper_path_trials(PAPER_KD["human"], sensor_period=T,
                                  sensor_latency=0.0, progress=progress)
        _rcm_figures(outputs, runs, plt)
        _rcm_error_figure(outputs, runs, offset, plt)
        _path_error_figure(outputs, {0.0: r1, PAPER_KD["human"]: r2}, plt)
        _write_table(outputs.path("table1.csv"), t1)
        _write_table(outputs.path("table2.csv"), t2)
        elapsed = time.perf_counter() - t0
        section = _section(t1, t2, s1, s2, runs, offset)
        # the README's other sections belong to other programs: the section is
        # replaced at commit time, under the folder's lock
        outputs.update_text("README.md", lambda old: _with_section(old, section))
    if a.json:
        from analysis._cli import dumps

        print(dumps(_summary(out, t1, t2, elapsed)))
        return 0
    print(f"wrote {out}/fig2.png..fig5.png, rcm_error.png, path_error.png, "
          f"table1.csv, table2.csv, README.md ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    exit_main(main, "reproduce_paper.py")
