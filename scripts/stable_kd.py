"""Exact stable k_d intervals of a fixture design (D-decomposition).

Every option not given takes models.params.paper_design(task, user), so
``--task`` and ``--user`` alone give the paper's design.  The design's own
``k_d`` (``--k-d``, default paper_design's) is placed in the set: a ``k_d``
outside every stable piece is reported UNSTABLE with its spectral radius
(stdout; with ``--json`` also a warning on stderr), and so is an empty set.
Exit status 0 when the set was computed, 2 for bad options.  Example::

    python scripts/stable_kd.py --task path --user human --json

``--reference sine`` (path only): the Floquet stable pieces along the paper's
sine path (:func:`analysis.floquet.periodic_stable_kd_intervals`: spectral
radius of the monodromy over one curvature period, grid in ``ln g`` and
brentq; NOT certified, and only over the scanned range ``[g0/100, 4 g0]``
around the straight path's boundary ``g0``).
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import os
import sys

# The crossing pencils (2n + 1 = 95 for the 47-state operator loop, dozens
# of them for an operator box): one BLAS thread, as scripts/gain_map.py and
# check_margins.py; two threads on the loaded 2-core machine made one
# 95 x 95 eigenvalue problem 0.40 s instead of 0.012 s (measured, load 7).
# A user's setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    build_parser, call_or_exit, design_from_args, dumps, exit_main, task_json, task_text,
    task_units_line)
from analysis.stability import ARM_CAVEAT, stable_kd_intervals  # noqa: E402
from analysis.stability.results import format_end  # noqa: E402


def _design_status(task, user, kw, res, k_d, *, given):
    """Where the design's ``k_d`` lies in the stable set (and its radius)."""
    import itertools

    from analysis.spectral import loop_spectral_radius

    ranges = {k: v for k, v in kw.items() if isinstance(v, tuple)}
    if ranges:  # an operator box: the largest radius over its corners
        rho = max(float(loop_spectral_radius(task, user, k_d=k_d, **{**kw, **dict(
            zip(ranges, corner))})[0]) for corner in itertools.product(*ranges.values()))
    else:
        rho = float(loop_spectral_radius(task, user, k_d=k_d, **kw)[0])
    piece = res.piece(k_d)
    source = "given" if given else "paper_design default"
    warning = None
    if not res.intervals:
        warning = (f"no k_d in [0, 1) is stable for this design; k_d = {k_d:g} "
                   f"({source}) is UNSTABLE (spectral radius {rho:.6f})")
    elif piece is None:
        warning = (f"the design's k_d = {k_d:g} ({source}) is outside every "
                   f"stable piece: UNSTABLE (spectral radius {rho:.6f})")
    # proved: the set is certified and k_d is farther than its tolerance from
    # the piece's open ends (StableSet.proved_piece)
    proved = res.proved_piece(k_d) is not None
    return {"k_d": k_d, "source": source, "stable": piece is not None,
            "proved": proved, "piece": list(piece) if piece else None,
            "spectral_radius": rho, "warning": warning}


def _num(x, side=None):
    """Nine decimals; ten significant digits below 1e-4 (k_d* ~ 5e-13 at 1e12 N).

    ``side`` ``"lo"`` or ``"hi"``: the end of a stable piece, rounded inward
    (analysis.stability.results.format_end)."""
    spec = ".9f" if x == 0 or abs(x) >= 1e-4 else ".10g"
    return format(x, spec) if side is None else format_end(x, spec, side)


def _sine(parser, args, task, user, kw, k_d):
    """``--reference sine``: the Floquet pieces (analysis.floquet)."""
    from analysis.floquet import ASSUMPTIONS, floquet_exponent, periodic_stable_kd_intervals
    from analysis.floquet import sine_curve

    if task != "path":
        parser.error(f"--reference sine: needs --task path (got {task_text(task)!r})")
    from analysis.curvature import _KEYS

    extra = sorted(k for k, v in kw.items() if k not in _KEYS and v)
    if extra:
        parser.error(f"--reference sine: the Floquet model has no {extra} (allowed: "
                     f"{sorted(_KEYS)})")
    kw = {k: v for k, v in kw.items() if k in _KEYS}
    ranged = sorted(k for k, v in kw.items() if isinstance(v, (tuple, list)))
    if ranged:
        parser.error(f"--reference sine: takes single values, not ranges ({ranged})")
    curve = sine_curve()
    res = call_or_exit(parser, periodic_stable_kd_intervals, curve, user, **kw)
    g = k_d / (1.0 - k_d)
    expo = call_or_exit(parser, floquet_exponent, curve, g, user, **kw)
    lo, hi = res.searched
    inside = lo < k_d < hi
    if args.json:
        print(dumps({"task": task_json(task), "user": user, "reference": "sine", "parameters": kw,
                     "intervals": [list(p) for p in res.intervals],
                     "searched": list(res.searched), "certified": False,
                     "method": res.method, "note": res.note,
                     "ticks_per_period": res.design["ticks_per_period"],
                     "speed_ratio": res.design["speed_ratio"],
                     "design": {"k_d": k_d, "floquet_exponent_per_s": expo,
                                "stable": bool(expo < 0), "in_searched_range": inside}}))
        return 0
    pieces = ", ".join(f"({_num(a)}, {_num(b)})" for a, b in res.intervals)
    print(f"{task_text(task)}/{user} on the sine path: stable k_d pieces {pieces or 'none'} "
          f"within "
          f"the scanned [{_num(lo)}, {_num(hi)}] (NOT certified: Floquet grid + brentq)")
    verdict = "stable" if expo < 0 else "UNSTABLE"
    print(f"design k_d = {k_d:g}: largest Floquet exponent {expo:+.6g} /s: {verdict}"
          + ("" if inside else " (outside the scanned range)"))
    print(f"method {res.method}; {res.design['ticks_per_period']} ticks per period, "
          f"speed ratio {res.design['speed_ratio']:.6f}")
    print(f"assumptions: {ASSUMPTIONS}")
    return 0


def main(argv=None):
    parser = build_parser(
        "stable_kd.py",
        "Every sub-interval of k_d in [0, 1) where the linearised fixture loop "
        "is asymptotically stable, exact to 1e-9 (D-decomposition confirmed by "
        "eigenvalues).",
        k_d=True, ranges=True,
        json_help="print one JSON object on stdout: intervals (list of [lo, hi]), "
                  "closed (per piece, whether [lo, hi] include their ends), "
                  "certified, method, tolerance, crossings, parameters, design (the "
                  "design k_d: stable, piece, spectral_radius); with ranges (--arm-mass "
                  "0.5:3.0 ...: every operator in the box) also box, worst (the operator "
                  "setting each boundary) and note")
    parser.add_argument("--reference", choices=("straight", "sine"), default="straight",
                        help="the path's reference: straight (the canonical model, "
                             "default) or sine (the paper's sine path: Floquet "
                             "monodromy of the periodic linearisation, not certified)")
    args = parser.parse_args(argv)
    task, user, kw = design_from_args(parser, args, k_d=True)
    k_d = kw.pop("k_d")
    if args.reference == "sine":
        return _sine(parser, args, task, user, kw, k_d)
    res = call_or_exit(parser, stable_kd_intervals, task, user, **kw)
    design = _design_status(task, user, kw, res, k_d, given=args.k_d is not None)
    if design["warning"] and args.json:  # stdout is the JSON: say it on stderr
        print(f"stable_kd.py: warning: {design['warning']}", file=sys.stderr)
    if args.json:
        d = res.to_dict()
        out = {"task": task_json(task), "user": user, "parameters": kw,
               "intervals": d["intervals"], "closed": d["closed"],
               "certified": d["certified"], "method": d["method"],
               "tolerance": d["tolerance"], "confirm_max_diff": d["confirm_max_diff"],
               "dt": d["dt"], "crossings": d["crossings"], "design": design,
               "note": d["note"], "rounding": d["rounding"]}
        if res.box:
            out.update(box=d["box"], worst=d["worst"])
        print(dumps(out))
        return 0
    pieces = []
    for (lo, hi), (c_lo, c_hi) in zip(res.intervals, res.to_dict()["closed"]):
        pieces.append(f"{'[' if c_lo else '('}{_num(lo, 'lo')}, {_num(hi, 'hi')}"
                      f"{']' if c_hi else ')'}")
    print(f"{task_text(task)}/{user}: stable k_d pieces "
          f"{', '.join(pieces) or 'none: NO STABLE k_d'}"
          + ("" if res.certified else " (NOT certified)"))
    if task_units_line(task):
        print(task_units_line(task))
    if design["warning"]:
        print(f"WARNING: {design['warning']}")
    else:
        lo, hi = design["piece"]
        verdict = ("stable" if design["proved"] else "inside the set, NOT proved stable"
                   + ("" if not res.certified else
                      f" (within the tolerance {res.tolerance:g} of an end)"))
        print(f"design k_d = {k_d:g} ({design['source']}): {verdict}, in ({_num(lo, 'lo')}, "
              f"{_num(hi, 'hi')}), spectral radius {design['spectral_radius']:.6f}"
              + (" (largest over the box's corners)" if res.box else ""))
    print(f"method {res.method}, tolerance {res.tolerance:g}, brentq confirmation "
          f"{res.confirm_max_diff:.2g}"
          + (f"; rounding: {res.rounding}" + {"bounded": "", "eigenvalues": " (estimated, not "
                                               "bounded)", "estimated": " (from two "
                                               "evaluations, not bounded)", "computed": " (the "
                                               "evaluation bounded for the matrices as "
                                               "computed, not their construction)"}.get(res.rounding, "")
             if res.certified else ""))
    if not res.certified and not res.box:  # why (the box's note is printed below)
        print(f"NOTE: {res.note}")
    elif ARM_CAVEAT in res.note:
        print(f"NOTE: {ARM_CAVEAT}")
    if res.box:
        print("for every operator in " + ", ".join(
            f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in res.box.items()) + f": {res.note}")
        for w in res.worst:
            op = ", ".join(f"{k}={v:.6g}" for k, v in w["operator"].items())
            side = w.get("end") if w.get("end") in ("lo", "hi") else None
            print(f"  boundary k_d = {_num(w['k_d'], side)} set by {op}")
    for c in res.crossings:
        mark = " (boundary)" if c.boundary else ""
        print(f"  crossing k_d = {_num(c.value)} at {c.frequency:.6g} rad/s{mark}")
    return 0


if __name__ == "__main__":
    exit_main(main, "stable_kd.py")
