"""Gain, phase, delay and disk margins of a fixture design.

Every option not given takes models.params.paper_design(task, user) (k_d
included).  Example::

    python scripts/margins.py --task path --user human --k-d 0.08 --json

A range LO:HI of the operator (``--arm-mass 0.5:1.5``, ``--arm-damping``,
``--arm-stiffness``, ``--human-gain``, ``--human-delay``) gives the worst
margins over every operator in the box (analysis.robust.robust_margins):
the gain margins from the robust k_d set (certified by the Edge Theorem on
the tick-rate loop or branch and bound on the lifted camera loop, NOT
certified where it falls back to sampled operators), the worst phase and
delay margins certified in a bracket [lower, upper] where that set is
certified (analysis.robust_rotation: branch and bound with the loop's
rotation as one more axis; upper is a real operator's margin), and the
disk margin the same way (the disc of gains of the balanced disk as the
extra axis), else the smallest over the box's vertices and centre (NOT
proved); each with the operator that gives it.

Exit status
-----------
0  the margins were computed (whatever the design's stability: an unstable
   design prints UNSTABLE as its first line and on stderr, and exits 0);
1  only with --require-stable: the design is not verified stable (unstable,
   or stable by its spectral radius but in no piece of the exact stable
   k_d set, so its margins are not certified), or NOT PROVED (in a piece
   but within the set's tolerance of an open end);
2  invalid options (one line on stderr naming the option).
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    build_parser, call_or_exit, design_from_args, dumps, option_for, exit_main, task_json,
    task_text, task_units_line)
from analysis.margins import margins  # noqa: E402
from analysis.stability.results import format_end  # noqa: E402

_EPILOG = """exit status: 0 the margins were computed (also for an unstable design,
which is reported as UNSTABLE on the first line and on stderr); 1 with
--require-stable when the design is not verified stable (unstable, or not
inside a piece of the exact stable k_d set) or not proved (within the set's
tolerance of an end of its piece); 2 invalid options."""


def _fmt(x, spec=".6g", side=None):
    """``x`` formatted; ``side`` ``"down"`` (a margin, a bracket's lower end,
    a set's upper end) or ``"up"`` (a bracket's upper end, a lower gain
    margin, a set's lower end) rounds to the digits shown on the side that
    claims no more than is computed (analysis.stability.results.format_end)."""
    if x is None or x != x:  # None or nan
        return "-"
    if side is None or not isinstance(x, float) or math.isinf(x):
        return format(x, spec)
    return format_end(x, spec, {"down": "hi", "up": "lo"}[side])


def _verdict(m):
    """``(word, detail)``: "stable", "UNSTABLE", "NOT VERIFIED" or "NOT
    PROVED" (the last three also go to stderr)."""
    if getattr(m, "stable_set", None) is not None:  # an operator box
        s = m.stable_set
        if not m.stable:
            return "UNSTABLE", (
                f"k_d = {m.k_d:g} is outside the k_d set stable for every operator in "
                f"the box, {s.describe()}; largest spectral radius over the "
                f"{m.sampled} sampled operators {m.spectral_radius:.6f}; no margins")
        if not m.verified:
            return "NOT VERIFIED", (
                f"k_d = {m.k_d:g} is inside the robust k_d set, which is NOT "
                f"certified for every operator in the box ({s.method}); largest "
                f"spectral radius over the {m.sampled} sampled operators "
                f"{m.spectral_radius:.6f}")
        return "stable", (f"for every operator in the box, certified ({s.method}); "
                          f"largest spectral radius over the {m.sampled} sampled "
                          f"operators {m.spectral_radius:.6f}")
    if not m.stable:
        return "UNSTABLE", (f"spectral radius {m.spectral_radius:.6f} >= 1; "
                            f"no margins")
    if not m.verified:
        return "NOT VERIFIED", (
            f"spectral radius {m.spectral_radius:.6f} < 1 but k_d = {m.k_d:g} "
            f"is in no piece of the exact stable set; margins not certified")
    if m.proved is False:
        return "NOT PROVED", (
            f"spectral radius {m.spectral_radius:.6f} < 1 and k_d = {m.k_d:g} is in the "
            f"exact stable piece ({m.kd_min:g}, {m.kd_max:g}), but within the set's "
            f"tolerance {m.checks['within_end_tolerance']:g} of an end: stability not "
            f"proved; margins from that piece")
    return "stable", f"spectral radius {m.spectral_radius:.6f}"


def _operator(op):
    return ", ".join(f"{k}={v:g}" for k, v in op.items()) if op else "-"


def _print_box(task, user, m, word, detail):
    """The printout of :class:`analysis.robust.RobustMargins`."""
    rng = ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in m.stable_set.box.items())
    print(f"{word}: {task_text(task)}/{user}, k_d = {m.k_d:g}, operator box {rng}: {detail}")
    how = "certified" if m.certified else "NOT certified"
    print(f"  gain margin      {_fmt(m.gain_margin, side='down')} (lower "
          f"{_fmt(m.lower_gain_margin, side='up')}), k_d piece ({_fmt(m.kd_min, side='up')}, "
          f"{_fmt(m.kd_max, side='down')}), worst over the box ({how}), "
          f"set by {_operator(m.gain_margin_operator)}")
    w = m.worst_operator
    for key, label, spec, unit in (("phase_margin_deg", "phase margin ", ".4g", " deg"),
                                   ("delay_margin_s", "delay margin ", ".4g", " s"),
                                   ("disk_margin", "disk margin  ", ".4g", "")):
        b = getattr(m, "disk_margin_bounds" if key == "disk_margin"
                    else key.rsplit("_", 1)[0] + "_bounds", None)
        if b is not None:
            how = (f"worst over the box, certified: in [{_fmt(b[0], '.6g', 'down')}, "
                   f"{_fmt(b[1], '.6g', 'up')}]{unit}")
        else:
            how = f"smallest over {m.sampled} sampled operators: NOT proved"
        # the worst found: a real operator's margin (the bracket's upper end)
        print(f"  {label}    {_fmt(getattr(m, key), spec, 'up' if b is not None else None)}"
              f"{unit} at "
              f"{_operator(w.get(key))} ({how})")
    print(f"  {m.note}")


def _print_mimo(m):
    """A coupled m x m loop: where each figure above comes from, per channel."""
    c = m.checks
    cpm = c.get("common_phase_margin_deg")
    print(f"  coupled m x m loop: gain margin = the smallest of all channels together "
          f"{_fmt(c.get('common_gain_margin'), side='down')} (exact k_d set) and loop at a time "
          f"(set by {c.get('gain_margin_from')}); phase margin the smallest of loop at "
          f"a time and all channels rotated together {_fmt(cpm, '.4g', 'down')} deg"
          + ("" if c.get("common_phase_margin_certified", True) else " (NOT certified)")
          + f" (set by {c.get('phase_margin_from')}); delay margin loop at a time, "
          f"checked with extra servo ticks on the m x m loop; disk margin the multiloop "
          f"one (every channel perturbed at once)")
    print("  not covered by the gain, phase and delay margins: independent simultaneous "
          "perturbations of the channels (only the multiloop disk margin covers them)")
    for i, (lm, dm) in enumerate(zip(m.mimo.loop_at_a_time, m.mimo.loop_at_a_time_disk)):
        print(f"  channel {i} (others closed): gain margin {_fmt(lm.gain_margin, side='down')}, "
              f"phase {_fmt(lm.phase_margin_deg, '.4g', 'down')} deg at "
              f"{_fmt(lm.crossover_frequency, '.4g')} rad/s, delay "
              f"{_fmt(lm.delay_margin_s, '.4g', 'down')} s, disk {_fmt(dm.alpha, '.4g', 'down')}")
    d = m.mimo.disk
    print(f"  multiloop disk   {_fmt(d.alpha, '.4g', 'down')} at {_fmt(d.frequency, '.4g')} rad/s"
          + ("" if d.exact else " (a lower bound: D-scaled mu bound, m > 3)"))


def main(argv=None):
    parser = build_parser(
        "margins.py",
        "Stability margins of the linearised fixture loop, each checked by "
        "closed-loop eigenvalues (python-control's own figures only with "
        "--control, flagged where they disagree).",
        k_d=True, epilog=_EPILOG, ranges=True,
        json_help="print one JSON object on stdout: stable, verified, "
                  "gain_margin, lower_gain_margin, phase_margin_deg, "
                  "crossover_frequency, delay_margin_s, delay_margin_samples, "
                  "disk_margin, kd_max, ...; null means infinite (no crossing) "
                  "or undefined (unstable design)")
    parser.add_argument(
        "--require-stable", action="store_true",
        help="exit 1 when the design is not verified stable (unstable, or "
             "not inside a piece of the exact stable k_d set)")
    parser.add_argument(
        "--control", action="store_true",
        help="also run python-control's stability_margins and disk_margins "
             "as a cross-check and report each figure beside vfstab's with "
             "an 'agrees' flag (python-control 0.10.2 gets some wrong)")
    args = parser.parse_args(argv)
    task, user, kw = design_from_args(parser, args, k_d=True)
    box = {k: v for k, v in kw.items() if isinstance(v, tuple)}
    if box and args.control:
        parser.error(f"--control: python-control's margins are for one operator; "
                     f"drop --control or give single values, not ranges "
                     f"({', '.join(option_for(k) for k in box)})")
    if box:
        m = call_or_exit(parser, margins, task, user, **kw)
    else:
        m = call_or_exit(parser, margins, task, user,
                         python_control=bool(args.control), **kw)
    word, detail = _verdict(m)
    alarm = word != "stable"
    if alarm:
        print(f"margins.py: {word}: {task_text(task)}/{user}, k_d = {m.k_d:g}: {detail}",
              file=sys.stderr)
    # a point design's proof (Margins.proved); over a box RobustMargins.verified
    # (its .proved is a per-figure dict)
    proved = m.proved if isinstance(getattr(m, "proved", None), bool) else m.verified
    status = 1 if (args.require_stable and not proved) else 0
    if args.json:
        out = {"task": task_json(task), "user": user, "verdict": word,
               "parameters": {k: list(v) if isinstance(v, tuple) else v
                              for k, v in kw.items()}}
        out.update(m.to_dict() if box else m.to_dict(control=bool(args.control)))
        print(dumps(out))
        return status
    if box:
        _print_box(task, user, m, word, detail)
        return status
    if alarm:
        print(f"{word}: {task_text(task)}/{user}, k_d = {m.k_d:g}: {detail}")
    else:
        print(f"{task_text(task)}/{user}, k_d = {m.k_d:g}: stable ({detail})")
    if task_units_line(task):
        print(f"  {task_units_line(task)}")
    if m.checks.get("spectral_radius_rounds_to_1"):
        print("  the spectral radius rounds to 1: k_d is within rounding of an exact end "
              "of its stable piece")
    print(f"  gain margin      {_fmt(m.gain_margin, side='down')} (lower "
          f"{_fmt(m.lower_gain_margin, side='up')}), k_d piece ({_fmt(m.kd_min, side='up')}, "
          f"{_fmt(m.kd_max, side='down')})")
    print(f"  phase margin     {_fmt(m.phase_margin_deg, '.4g', 'down')} deg at "
          f"{_fmt(m.crossover_frequency, '.4g')} rad/s")
    print(f"  delay margin     {_fmt(m.delay_margin_s, '.4g', 'down')} s "
          f"({_fmt(m.delay_margin_samples, 'd')} whole samples of {m.dt:.4g} s)")
    print(f"  disk margin      {_fmt(m.disk_margin, '.4g', 'down')} (gain "
          f"x{_fmt(m.disk_gain_margin, '.4g', 'down')}, "
          f"phase {_fmt(m.disk_phase_margin_deg, '.4g', 'down')} deg)")
    if m.mimo is not None:
        _print_mimo(m)
    if args.control:
        agree = m.control_agreement
        if not agree:
            print(f"  python-control   not run ({m.control.get('skipped') or m.control.get('error') or 'no margins'})")
        for key, item in agree.items():
            flag = "agrees" if item["agrees"] else "DISAGREES (vfstab's figure is the checked one)"
            print(f"  python-control {key:<4} {_fmt(item['python_control'])} "
                  f"(vfstab {_fmt(item['vfstab'])}): {flag}")
    return status


if __name__ == "__main__":
    exit_main(main, "margins.py")
