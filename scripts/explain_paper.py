"""The paper's k_d observations explained by the stability analysis.

Prints (as Markdown tables) the numbers of the section "Stability analysis
of the paper's choices" of paper_figs/README.md, and writes its figures:

* OUT/analysis_root_locus.png - root loci in k_d (cone autonomous, path
  cooperative, path without camera latency), the paper's k_d marked;
* OUT/analysis_kd_factors.png - the cooperative path's stable k_d limit with
  each factor replaced by the autonomous cone's, one at a time;
* OUT/analysis_kd_runs.png - the full nonlinear simulator (sine path,
  operator with tremor and noise; cone with joint-space integration) below
  and above the linear boundary.

All on the documented defaults (models.params).  The default folder
``out/paper_figs`` is outside the tracked tree; ``--out paper_figs``
regenerates the tracked copy.  Example::

    python scripts/explain_paper.py --out paper_figs
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import csv
import math
import os
import sys
import warnings

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

import numpy as np  # noqa: E402

from analysis._cli import (  # noqa: E402
    Parser,
    add_progress_option,
    dumps,
    out_or_exit,
    progress_bar,
    progress_wanted,
    exit_main,
    say,
)
from analysis.curvature import frozen_curvature_boundary, sine_curvature_shift  # noqa: E402
from analysis.io import OutputSet  # noqa: E402
from analysis.paper_readings import cone_gain_ranges, kd_gap_split  # noqa: E402
from analysis.rootlocus import MAX_POINTS, kd_root_locus, plot_root_locus  # noqa: E402
from analysis.stability import StabilityWarning, stable_intervals, stable_kd_intervals  # noqa: E402
from analysis.validate import (  # noqa: E402
    PAPER_CHOICES,
    VALIDATION_TARGET,
    design_figures,
    explain_kd_gap,
    loop_delay,
    plot_kd_gap,
)
from analysis.validate.plot import format_down  # noqa: E402
from analysis.stability.results import format_end  # noqa: E402
from models.params import PAPER_KD, paper_design  # noqa: E402
from models.simulate import simulate  # noqa: E402


def _f(x, spec=".4g", side=None):
    """``x`` formatted; ``side`` ``"down"`` (a stable set's upper end, a
    boundary, a margin) or ``"up"`` (a piece's lower end) rounds to the digits
    shown on the side on which "stable up to X" is true (format_end)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    if side is not None and isinstance(x, float):
        return format_end(x, spec, {"down": "hi", "up": "lo"}[side])
    return format(x, spec)


def _d(x, spec):
    """A boundary or a margin, rounded down to ``spec``'s digits."""
    return _f(float(x), spec, "down")


def _crossings(task, user, **params):
    s = stable_kd_intervals(task, user, **params)
    c = [x for x in s.crossings if x.boundary][0]
    return dict(kd=c.value, z=[c.z.real, c.z.imag], angle_rad=float(np.angle(c.z)),
                freq_hz=c.frequency / (2 * math.pi), freq_rad_s=c.frequency, dt=s.dt)


def _root_locus(outputs, n, rows):
    import matplotlib.pyplot as plt

    cases = [("rcm", "perfect", {}, PAPER_KD["perfect"], 1.3, (0.9, 0.98, 0.99)),
             ("path", "human", {}, PAPER_KD["human"], 1.6, (0.05, 0.1, 0.15)),
             ("path", "perfect", {"sensor_latency": 0.0}, None, 1.6, (0.1, 0.2, 0.3))]
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.4))
    for ax, (task, user, extra, kd, lim, labels) in zip(axes, cases):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)
            rl = kd_root_locus(task, user, n=n, **extra)
        plot_root_locus(rl, ax, lim=lim, labels=labels)
        if kd is not None:
            rp = kd_root_locus(task, user, k_d=[kd], **extra)
            i = int(np.argmin(np.abs(rp.k_d - kd)))
            P = rp.poles[i]
            P = P[np.argsort(-np.abs(P))[:2]]  # the dominant pair / pole
            ax.scatter(P.real, P.imag, marker="s", color="C2", zorder=5, s=30,
                       label=f"paper's k_d = {kd:g} (dominant poles)")
            ax.legend(loc="lower left", fontsize=8)
        if extra:
            ax.set_title(ax.get_title() + "\nwithout camera latency", fontsize=10)
    fig.tight_layout()
    path = outputs.savefig("analysis_root_locus.png", fig, dpi=110)
    plt.close(fig)
    return path


def _runs(outputs, duration):
    """The full simulator below and above the linear boundary."""
    import matplotlib.pyplot as plt

    res = {}
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.6))
    specs = (("path", "human", 1e-3, (0.08, 0.18, 0.21, 0.5)),
             ("rcm", "perfect", 0.02, (0.5, 0.99, 0.996, 0.998)))
    for ax, (task, user, e0, kds) in zip(axes, specs):
        kd_star = stable_kd_intervals(task, user).intervals[0][1]
        kw = dict(duration=duration) if task == "rcm" else {}
        r = simulate(task, user, k_d=np.array(kds), initial_error=e0, progress=False, **kw)
        d = paper_design(task, user)
        scale = 1e3 if task == "path" else 1.0
        unit = "mm" if task == "path" else "rad"
        rows = []
        for j, kd in enumerate(kds):
            g = kd / (1 - kd)
            t_end = float(r.metrics["execution_time"][j])
            sel = (r.time >= 0.5 * t_end) & (r.time <= t_end)
            e = r.errors[sel, j]
            rms_tail = float(np.sqrt(np.mean(e ** 2)))
            # oscillation frequency from the sign changes about the mean
            sc = np.count_nonzero(np.diff(np.sign(e - e.mean())) != 0)
            freq = sc / (2.0 * (r.time[sel][-1] - r.time[sel][0]))
            rows.append(dict(k_d=kd, stable_linear=bool(kd < kd_star),
                             final_error=float(r.metrics["final_error"][j]),
                             rms_error_second_half=rms_tail,
                             rms_error_units=rms_tail * d["error_scale"],
                             oscillation_hz_second_half=float(freq),
                             saturation_level=1.0 / (g * d["error_scale"]),
                             execution_time_s=t_end,
                             diverged=bool(r.diverged[j])))
            keep = r.time <= t_end
            # the linearly unstable runs beneath the others: their sustained
            # oscillation fills a band that hid the cone's k_d = 0.5 decay
            ax.semilogy(r.time[keep], np.maximum(np.abs(r.errors[keep, j]) * scale, 1e-12),
                        lw=0.7, zorder=1.5 if kd >= kd_star else 2.5,
                        label=f"k_d = {kd:g}" + (" (linear: unstable)"
                                                 if kd >= kd_star else ""))
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"|error| ({unit})")
        ax.set_title(f"{task}/{user}, full simulator (linear boundary k_d* = "
                     f"{format_down(kd_star)})",
                     fontsize=10)
        # the cone's legend in the empty band between the limit cycle and the
        # settled runs (upper right it hides the k_d = 0.5 decay)
        ax.legend(fontsize=8, loc="lower right" if task == "path" else "center right")
        res[f"{task}/{user}"] = dict(kd_star=kd_star, initial_error=e0, runs=rows)
    fig.tight_layout()
    path = outputs.savefig("analysis_kd_runs.png", fig, dpi=110)
    plt.close(fig)
    return path, res


def _validation_summary(path):
    if not os.path.exists(path):
        return None
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["status"] == "validated"]
    rel = np.array([float(r["rel_disagreement"]) for r in rows])
    rot = np.array([float(r["rotation_angle_rad"]) for r in rows])
    relr = np.array([float(r["rel_disagreement_rotated"] or "nan") for r in rows])
    small = rot <= 0.1
    cone = np.array([r["task"] == "rcm" for r in rows])
    relg = np.array([float(r["rel_disagreement_g"]) for r in rows])
    big = cone & ~small
    return dict(n_cases=len(rows), max_rel=float(rel.max()),
                cone_rel_g_range=[float(relg[cone].min()), float(relg[cone].max())],
                cone_max_rel_g_turn_over_0p1=float(relg[big].max()) if big.any() else None,
                one_d_shift_at_max_turn=float(1 / np.cos(rot[cone].max()) - 1),
                n_over_target=int(np.sum(rel > VALIDATION_TARGET)),
                max_rel_rotation_le_0p1=float(rel[small].max()),
                n_rotation_le_0p1=int(small.sum()),
                max_rel_rotated=float(np.nanmax(relr)) if np.any(np.isfinite(relr[rot > 0]))
                else None,
                max_rotation_angle=float(rot.max()),
                horizon_s=[min(float(r["horizon_s"]) for r in rows),
                           max(float(r["horizon_s"]) for r in rows)],
                median_rel=float(np.median(rel)))


def _curvature_against_full(path):
    """The sine's quasi-static curvature prediction against the full simulator."""
    if not os.path.exists(path):
        return None
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh)
                if r["task"] == "path" and r["user"] == "perfect" and r["status"] == "validated"
                and r["kd_simulated"] and not r["note"].startswith("unresolved")]
    g = lambda k: k / (1.0 - k)  # noqa: E731
    keys = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
            "sensor_latency", "error_scale")
    res = []
    for r in rows:
        kl, ks = float(r["kd_linear"]), float(r["kd_simulated"])
        if not (math.isfinite(ks) and 0 < ks < 1):
            continue
        d = {k: float(r[k]) for k in keys}
        sc = sine_curvature_shift("perfect", n_points=48, **d)
        lo, hi = float(r["kd_bracket_lo"]), float(r["kd_bracket_hi"])
        res.append(dict(label=r["label"], estimate=r["estimate"],
                        sim=math.log(g(ks) / g(kl)), pred=sc.log_shift,
                        crest=sc.crest.log_shift,
                        half_bracket=0.5 * math.log(g(hi) / g(lo))))
    if not res:
        return None
    inter = [x for x in res if x["estimate"] == "interpolated"]
    mid = [x for x in res if x["estimate"] != "interpolated"]
    dif = np.array([abs(x["pred"] - x["sim"]) for x in inter]) if inter else np.array([np.nan])
    top = max(res, key=lambda x: x["sim"])
    return dict(n=len(res), n_interp=len(inter), max_diff_interp=float(np.max(dif)),
                median_diff_interp=float(np.median(dif)), n_mid=len(mid),
                n_mid_within=sum(abs(x["pred"] - x["sim"]) <= x["half_bracket"] for x in mid),
                max_sim=top["sim"], max_sim_label=top["label"], max_sim_pred=top["pred"],
                rows=res)


def main(argv=None):
    p = Parser(prog="explain_paper.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", default=os.path.join("out", "paper_figs"),
                   help="output folder (default out/paper_figs, outside the tracked "
                        "tree; --out paper_figs regenerates the tracked copy)")
    p.add_argument("--locus-points", type=int, default=300,
                   help=f"uniform k_d points of each root locus, in [10, {MAX_POINTS}] "
                        f"(default 300)")
    p.add_argument("--duration", type=float, default=8.0,
                   help=f"simulated time of the cone runs, in (0, {MAX_DURATION:g}] s "
                        f"(default 8)")
    p.add_argument("--no-figures", action="store_true", help="print the numbers only")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_progress_option(p)
    args = p.parse_args(argv)
    if not 10 <= args.locus_points <= MAX_POINTS:
        p.error(f"--locus-points: locus_points={args.locus_points} is outside "
                f"[10, {MAX_POINTS}] (analysis.rootlocus.MAX_POINTS)")
    if not 0 < args.duration <= MAX_DURATION:  # also refuses nan and inf
        p.error(f"--duration: duration={args.duration:g} is outside "
                f"(0, {MAX_DURATION:g}] s (the four cone runs record every tick)")
    # the output folder is checked (and created) before any work; the figures
    # are committed together at the end (manifest explain_paper.manifest.json)
    outputs = None if args.no_figures else out_or_exit(p, OutputSet, args.out,
                                                       "explain_paper", files=FIGURES)
    with progress_bar(progress_wanted(args), total=5 if args.no_figures else 8,
                      desc="explain_paper", unit="step") as bar:
        if outputs is None:
            out, figs, lines = _explain(args, bar, None)
        else:
            with outputs:
                out, figs, lines = _explain(args, bar, outputs)
    if args.json:
        print(dumps(out))
    else:
        say("\n".join(lines))
        for f in figs:
            say(f"wrote {f}")
    return 0


#: The figures of one run (``--no-figures``: none).
#: Longest --duration (s) of the cone runs: ten minutes of motion, 75 times
#: the default 8 s (the runs pass the cone's oscillation many times over);
#: the four runs record every tick (180 000 ticks each at 300 Hz).  1e300
#: was a MemoryError after 38 s of other work.
MAX_DURATION = 600.0

FIGURES = ("analysis_root_locus.png", "analysis_kd_factors.png", "analysis_kd_runs.png")


def _explain(args, bar, outputs):
    """The tables (``lines``), the JSON object and the figures."""
    out = {}
    lines = []
    say = lines.append

    # 1. why too high a k_d goes unstable ---------------------------------
    cr = {"rcm/perfect": _crossings("rcm", "perfect"),
          "rcm/human": _crossings("rcm", "human"),
          "path/perfect": _crossings("path", "perfect"),
          "path/human": _crossings("path", "human"),
          "path/perfect, no camera latency": _crossings("path", "perfect", sensor_latency=0.0),
          "path/perfect, no latency, no servo delay": _crossings(
              "path", "perfect", sensor_latency=0.0, servo_delay=0.0)}
    out["crossings"] = cr
    bar.update(1)
    say("### Root locus: where the closed-loop root leaves the unit circle\n")
    say("| design | k_d* | z at the crossing | angle (rad) | frequency (Hz) | sample dt (ms) |")
    say("| --- | --- | --- | --- | --- | --- |")
    for k, c in cr.items():
        say(f"| {k} | {_d(c['kd'], '.6f')} | {c['z'][0]:.4f} {c['z'][1]:+.4f}j | "
            f"{c['angle_rad']:.4f} | {c['freq_hz']:.3f} | {c['dt'] * 1e3:.3f} |")
    # closed forms of the cone (z^2 - z + T a = 0)
    say(f"\nCone closed form z^2 - z + T a = 0: breakaway T a = 1/4 at k_d = 75/76 = "
        f"{75 / 76:.6f}; crossing T a = 1 at k_d = 300/301 = {_d(300 / 301, '.6f')}, "
        f"z = exp(j pi/3) = {math.cos(math.pi / 3):.4f}+{math.sin(math.pi / 3):.4f}j.")
    taus = {k: loop_delay(paper_design(*k.split("/"))) for k in ("rcm/perfect", "path/perfect")}
    out["loop_delay_s"] = taus
    for k, tau in taus.items():
        g = cr[k]["kd"] / (1 - cr[k]["kd"])
        d = paper_design(*k.split("/"))
        a_star = d["c"] * (1 - d["c_tau"]) * d["force"] * d["error_scale"] * g
        say(f"{k}: loop delay tau = T(d + LN + N/2) = {tau * 1e3:.3f} ms; "
            f"a* exact = {_d(a_star, '.4g')} 1/s, pi/(2 tau) = {math.pi / (2 * tau):.4g} 1/s; "
            f"crossing {cr[k]['freq_rad_s']:.4g} rad/s")

    bar.update(1)
    # 2. the factors -------------------------------------------------------
    for base in (("path", "human"), ("path", "perfect")):
        x = explain_kd_gap(base, ("rcm", "perfect"))
        key = "/".join(base)
        out[f"factors_{key}"] = dict(
            base_kd=x.base_step.kd_star, target_kd=x.target_step.kd_star,
            total_log_ratio=x.total_log_ratio, tau_s=x.tau, a_star_approx=x.a_star_approx,
            speed=x.speed, chain_residual=x.chain_residual,
            one_at_a_time=[dict(name=s.name, replaced=s.replaced, kd_star=s.kd_star,
                                g_star=s.g_star, log_ratio=s.log_ratio, a_star=s.a_star)
                           for s in x.one_at_a_time],
            grouped=[dict(name=s.name, kd_star=s.kd_star, log_ratio=s.log_ratio,
                          a_star=s.a_star) for s in x.grouped],
            chain=[dict(name=s.name, kd_star=s.kd_star, log_ratio=s.log_ratio)
                   for s in x.chain])
        say(f"\n### {key} -> rcm/perfect: k_d* {_d(x.base_step.kd_star, '.6f')} -> "
            f"{_d(x.target_step.kd_star, '.6f')}, ln(g*_rcm / g*_path) = {x.total_log_ratio:.3f} "
            f"(g* x {math.exp(x.total_log_ratio):.4g})\n")
        say("| replaced (one at a time) | value put in | k_d* | g* | ln(g*/g*_base) | "
            "share of the total | a* (1/s) |")
        say("| --- | --- | --- | --- | --- | --- | --- |")
        for s in list(x.one_at_a_time) + [None] + list(x.grouped):
            if s is None:
                say("| **groups** | | | | | | |")
                continue
            rep = ", ".join(f"{k}={v:.6g}" if not isinstance(v, str) else f"{k}={v}"
                            for k, v in s.replaced.items())
            say(f"| {s.name} | {rep} | {_f(s.kd_star, '.6g', 'down')} | "
                f"{_f(s.g_star, '.5g', 'down')} | "
                f"{s.log_ratio:+.3f} | {100 * s.log_ratio / x.total_log_ratio:+.0f} % | "
                f"{_d(s.a_star, '.4g')} |")
        say("\ncumulative: " + " -> ".join(
            [f"{key} {_d(x.base_step.kd_star, '.6f')}"]
            + [f"+{s.name} {_d(s.kd_star, '.6f')}" for s in x.chain])
            + f" (residual against rcm/perfect {x.chain_residual:.1e})")
        say(f"loop delay {x.tau[0] * 1e3:.3f} ms vs {x.tau[1] * 1e3:.3f} ms "
            f"(ratio {x.tau[0] / x.tau[1]:.3g}); speed c F s = {x.speed[0]:.4g} px/s vs "
            f"{x.speed[1]:.4g} rad/s (ratio {x.speed[0] / x.speed[1]:.4g})")

    bar.update(1)
    # 2b. the unit-invariant split and the unit of u ----------------------
    sp = kd_gap_split(("path", "human"), ("rcm", "perfect"))
    out["gap_split"] = dict(
        kd_star=sp.kd_star, a_star=sp.a_star, b=sp.b, log_ratio=sp.log_ratio,
        log_a_ratio=sp.log_a_ratio, log_b_ratio=sp.log_b_ratio,
        a_star_no_operator=sp.a_star_no_operator, speed_ratio=sp.speed_ratio,
        compliance_ratio=sp.compliance_ratio,
        units=[dict(unit=u.unit, error_scale=u.error_scale, kd_star=u.kd_star_base,
                    g_star=u.g_star_base, a_star=u.a_star_base, log_ratio=u.log_ratio)
               for u in sp.units])
    say("\n### Unit-invariant split: path/human -> rcm/perfect\n")
    say("| part | path/human | rcm/perfect | ln ratio | share |")
    say("| --- | --- | --- | --- | --- |")
    say(f"| critical loop gain a* (1/s): timing, operator, rotating frame | "
        f"{_d(sp.a_star[0], '.4g')} | {_d(sp.a_star[1], '.4g')} | {sp.log_a_ratio:+.3f} | "
        f"{100 * sp.share_timing:.0f} % |")
    say(f"| gain per unit g, b = c (1 - c_tau) F s (1/s) | {sp.b[0]:.4g} | {sp.b[1]:.4g} | "
        f"{-sp.log_b_ratio:+.3f} | {100 * sp.share_gain:.0f} % |")
    say(f"| g* = a*/b | {_d(sp.kd_star[0] / (1 - sp.kd_star[0]), '.5g')} | "
        f"{_d(sp.kd_star[1] / (1 - sp.kd_star[1]), '.5g')} | {sp.log_ratio:+.3f} | 100 % |")
    say(f"\na* without the operator (path): {_d(sp.a_star_no_operator, '.4g')} 1/s "
        f"(ln {math.log(sp.a_star[0] / sp.a_star_no_operator):+.3f}); b ratio = c F s ratio "
        f"{sp.speed_ratio:.4g} x (1 - c_tau) ratio {sp.compliance_ratio:.4g}\n")
    say("| path error counted in | path k_d* | path g* | path a* (1/s) | "
        "ln(g*_rcm / g*_path) |")
    say("| --- | --- | --- | --- | --- |")
    for u in sp.units:
        say(f"| {u.unit} | {_d(u.kd_star_base, '.6f')} | {_d(u.g_star_base, '.5g')} | "
            f"{_d(u.a_star_base, '.6g')} | {u.log_ratio:+.3f} |")
    cr_ = cone_gain_ranges()
    out["cone_ranges"] = dict(kd_star=cr_.kd_star, g_star=cr_.g_star, arm=cr_.arm)
    say("\ncone stable limits: " + "; ".join(
        f"{k}: k_d* {_f(v, '.6f', 'down')}, g* {_f(cr_.g_star[k], '.4g', 'down')}"
        for k, v in cr_.kd_star.items())
        + f" (arm {cr_.arm[0]:g} kg, {cr_.arm[1]:g} N s/m, {cr_.arm[2]:g} N/m, "
        f"lever {cr_.arm[3]:g} m; nan/-: no stable k_d)")

    # 2c. the path's curvature ---------------------------------------------
    say("\n### Path curvature: frozen at the crest, averaged over the sine\n")
    say("| design | crest turn (rad) | forced offset g s e_0 | k_d* straight | "
        "k_d* at the crest | ln(g*/g*_0) crest | offset only | turn only | speed only | "
        "sine (quasi-static) |")
    say("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    out["curvature"] = {}
    for user in ("perfect", "human"):
        d = paper_design("path", user)
        d.pop("k_d")
        sc = sine_curvature_shift(user, **d)
        b = sc.crest
        parts = [frozen_curvature_boundary(b.curvature, user, terms=(t,), **d).log_shift
                 for t in ("offset", "turn", "speed")]
        out["curvature"][f"path/{user}"] = dict(
            curvature=b.curvature, mean_turn_rad=b.mean_turn_rad,
            steady_epsilon=b.steady_epsilon, kd_star_crest=b.kd_star,
            kd_star_straight=b.g_star_straight / (1 + b.g_star_straight),
            log_shift_crest=b.log_shift, log_shift_parts=parts,
            log_shift_sine=sc.log_shift, turn_feedback_per_s=b.turn_feedback_per_s)
        say(f"| path/{user} | {b.mean_turn_rad:.3f} | {b.steady_epsilon:.3f} | "
            f"{_d(b.g_star_straight / (1 + b.g_star_straight), '.6f')} | {_d(b.kd_star, '.6f')} | "
            f"{b.log_shift:+.4f} | {parts[0]:+.4f} | {parts[1]:+.4f} | {parts[2]:+.4f} | "
            f"{sc.log_shift:+.4f} |")
    cmp_ = _curvature_against_full(os.path.join(args.out, "validation_full.csv"))
    out["curvature_against_full"] = cmp_
    if cmp_:
        say(f"\nagainst validation_full.csv (sine path, perfect user, resolved cases; "
            f"ln(g_sim/g*) against the quasi-static prediction): {cmp_['n']} cases; "
            f"interpolated estimates: {cmp_['n_interp']}, largest |difference| "
            f"{cmp_['max_diff_interp']:.4f} (median {cmp_['median_diff_interp']:.4f}); "
            f"bracket-midpoint estimates: {cmp_['n_mid_within']} of {cmp_['n_mid']} within "
            f"their half bracket; largest simulated shift {cmp_['max_sim']:+.4f} "
            f"({cmp_['max_sim_label']}) against a prediction of {cmp_['max_sim_pred']:+.4f}")
        say("\n| case | estimate | simulated ln(g/g*) | predicted | crest frozen |")
        say("| --- | --- | --- | --- | --- |")
        for r in cmp_["rows"]:
            say(f"| {r['label']} | {r['estimate']} | {r['sim']:+.4f} | {r['pred']:+.4f} | "
                f"{r['crest']:+.4f} |")

    # 3. the paper's choices ----------------------------------------------
    say("\n### Margins of the paper's choices (and 0.5 on the path)\n")
    say("| design | k_d | a (1/s) | h (1/s) | spectral radius | time constant (s) | "
        "gain margin | phase margin (deg) | delay margin (s) | whole samples | disk margin | "
        "k_d max |")
    say("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    out["paper_choices"] = []
    for task, user, kd in PAPER_CHOICES:
        f = design_figures(task, user, kd)
        m = f.margins
        rec = dict(task=task, user=user, k_d=kd, a=f.a, h=f.h,
                   spectral_radius=f.spectral_radius, time_constant_s=f.time_constant_s,
                   dominant_frequency_hz=f.dominant_frequency_hz, kd_max=f.kd_max,
                   dt=f.dt, margins=None if m is None else m.to_dict())
        out["paper_choices"].append(rec)
        if m is None:
            tc = (f"grows x e every {-f.time_constant_s:.4g} s "
                  f"({f.dominant_frequency_hz:.3g} Hz)")
            say(f"| {task}/{user} | {kd:g} | {f.a:.4g} | {f.h:.3g} | {f.spectral_radius:.4f} "
                f"| {tc} | unstable | - | - | - | - | {_d(f.kd_max, '.6f')} |")
        else:
            say(f"| {task}/{user} | {kd:g} | {f.a:.4g} | {f.h:.3g} | {f.spectral_radius:.6f} "
                f"| {f.time_constant_s:.4g} | {_f(m.gain_margin, side='down')} | "
                f"{_f(m.phase_margin_deg, side='down')} | "
                f"{_f(m.delay_margin_s, side='down')} | {_f(m.delay_margin_samples, 'd')} | "
                f"{_f(m.disk_margin, side='down')} | {_d(f.kd_max, '.6f')} |")
    bar.update(1)
    # force limits: the loop gain is proportional to the user's force
    say("\n### Largest stable force at the paper's k_d (the loop gain grows with ||f||)\n")
    say("| design | k_d | nominal force | stable force range | method |")
    say("| --- | --- | --- | --- | --- |")
    out["force_limits"] = []
    for task, user, kd in (("rcm", "perfect", 0.5), ("rcm", "human", 0.08),
                           ("rcm", "human", 0.5), ("path", "human", 0.08),
                           ("path", "perfect", 0.08)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)
            s = stable_intervals("force", task, user, k_d=kd)
        F0 = paper_design(task, user)["force"]
        unit = "N m" if task == "rcm" else "N"
        iv = [(lo, hi) for lo, hi in s.intervals]
        out["force_limits"].append(dict(task=task, user=user, k_d=kd, nominal=F0,
                                        intervals=iv, method=s.method,
                                        certified=s.certified, period=s.period,
                                        searched=s.searched))
        # the pieces' ends inward (a lower end up, an upper end down)
        rng = ", ".join(f"({_f(float(lo), '.4g', 'up')}, {_f(float(hi), '.4g', 'down')})"
                        for lo, hi in iv) + f" {unit}"
        if s.period is not None:
            rng += f", repeating every {s.period:.4g} {unit}"
        elif s.searched is not None:
            rng += f" (searched up to {s.searched[1]:.4g} {unit})"
        how = s.method + ("" if s.certified else ", NOT certified")
        say(f"| {task}/{user} | {kd:g} | {F0:g} {unit} | {rng} | {how} |")

    bar.update(1)
    # 4. the full simulator and the validation ---------------------------------
    figs = []
    if outputs is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        figs.append(_root_locus(outputs, args.locus_points, None))
        bar.update(1)
        x = explain_kd_gap(("path", "human"), ("rcm", "perfect"))
        fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
        plot_kd_gap(x, axes, split=kd_gap_split(("path", "human"), ("rcm", "perfect")))
        fig.tight_layout()
        figs.append(outputs.savefig("analysis_kd_factors.png", fig, dpi=110))
        plt.close(fig)
        bar.update(1)
        path, runs = _runs(outputs, args.duration)
        bar.update(1)
        figs.append(path)
        out["full_simulator_runs"] = runs
        say("\n### Full simulator (sine path with the default operator; cone with "
            "joint-space integration)\n")
        say("| design | k_d | linear model | final error | RMS error, 2nd half | "
            "same in error units (px; rad) | oscillation (Hz), 2nd half | 1/(g s) | "
            "execution time (s) | diverged |")
        say("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for k, v in runs.items():
            for r in v["runs"]:
                say(f"| {k} | {r['k_d']:g} | {'stable' if r['stable_linear'] else 'unstable'} "
                    f"| {r['final_error']:.3g} | {r['rms_error_second_half']:.3g} | "
                    f"{r['rms_error_units']:.3g} | {r['oscillation_hz_second_half']:.3g} | {r['saturation_level']:.3g} | {r['execution_time_s']:.4g} | "
                    f"{r['diverged']} |")
    val = _validation_summary(os.path.join(args.out, "validation.csv"))
    out["validation"] = val
    if val:
        say(f"\nvalidation.csv: {val['n_cases']} cases, max rel. disagreement "
            f"{val['max_rel']:.3e}, median {val['median_rel']:.2e}, {val['n_over_target']} over "
            f"{VALIDATION_TARGET:g}; {val['n_rotation_le_0p1']} cases with Delta <= 0.1 rad: "
            f"max {val['max_rel_rotation_le_0p1']:.3e}; largest error-frame turn "
            f"{val['max_rotation_angle']:.3g} rad; simulated horizons "
            f"{val['horizon_s'][0]:.3g}-{val['horizon_s'][1]:.3g} s; "
            + ("the linear model includes the rotating frame" if val["max_rel_rotated"] is None
               else f"against the cos-scaled linear boundary: max {val['max_rel_rotated']:.3e}")
            + f"; cone residuals in g {val['cone_rel_g_range'][0]:.2g}-"
            f"{val['cone_rel_g_range'][1]:.2g}, at Delta > 0.1 rad at most "
            f"{_f(val['cone_max_rel_g_turn_over_0p1'], '.2g')}, against 1/cos(Delta) - 1 = "
            f"{val['one_d_shift_at_max_turn']:.3g} at the largest turn (a non-rotating model)")
    out["figures"] = figs
    return out, figs, lines


if __name__ == "__main__":
    exit_main(main, "explain_paper.py")
