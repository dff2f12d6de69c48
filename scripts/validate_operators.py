"""Certified designs against operators of their class in the simulator.

Two campaigns (analysis.operator_validation), on the canonical straight
path from a small initial error:

* box: the robust k_d set of an arm box (certified, camera every tick),
  just inside its upper end, against every vertex, random interior arms and
  arms that vary in time within the box (switching, drift, jumps between
  vertices); just outside, the set's worst operator;
* passive: designs whose hand port is positive real (servo delay 0), just
  below kd_max, against random positive-real impedances (mass/spring/damper
  branch sums and Cayley transforms of order 1-3) acting on the current
  tick's motion; just outside kd_max, the worst operator found.

Example::

    python scripts/validate_operators.py --quick
    python scripts/validate_operators.py --json --out out/operators.json

Exit status
-----------
0  every run inside the certified range decays (the soundness check); the
   outside check (the worst operator found grows) is printed either way,
   NOT TIGHT where it does not;
1  a run inside the certified range does not decay (a certified design
   destabilised: printed first and on stderr);
2  invalid options.
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser, atomic_write_text, call_or_exit, dumps, exit_main)
from analysis.io import OutputPathError, check_output_file  # noqa: E402


def main(argv=None):
    from analysis.operator_validation import PASSIVE_DESIGNS

    parser = Parser(prog="validate_operators.py", description=__doc__.split("\n\n")[0],
                    epilog="exit status: 0 every check holds; 1 a check failed; "
                           "2 invalid options.")
    parser.add_argument("--campaign", choices=("box", "passive", "both"), default="both")
    parser.add_argument("--box-camera", choices=("tick", "paper"), default="tick",
                        help="box campaign's camera: tick (every servo tick, one tick of "
                             "latency: the robust set is certified; default) or paper (10 "
                             "ticks a frame, one frame of latency: the set is sampled, NOT "
                             "certified)")
    parser.add_argument("--designs", nargs="+", choices=sorted(PASSIVE_DESIGNS),
                        default=sorted(PASSIVE_DESIGNS), metavar="NAME",
                        help="passive designs (default all: " + ", ".join(
                            sorted(PASSIVE_DESIGNS)) + ")")
    parser.add_argument("--operators", type=int, default=40, metavar="N",
                        help="random operators per passive design (1-2000, default 40)")
    parser.add_argument("--random", type=int, default=8, metavar="N",
                        help="random constant box arms (0-2000, default 8)")
    parser.add_argument("--varying", type=int, default=4, metavar="N",
                        help="time-varying box arms of each kind (1-500, default 4)")
    parser.add_argument("--duration", type=float, default=6.0, metavar="S",
                        help="seconds of each run (0.2-120, default 6)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (>= 0)")
    parser.add_argument("--quick", action="store_true",
                        help="2 s runs, 10 passive operators, 2 varying arms of each kind")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="also write the JSON to FILE (atomically)")
    args = parser.parse_args(argv)
    if args.quick:
        args.duration, args.operators, args.varying, args.random = 2.0, 10, 2, 4
    for name, v, lo, hi in (("--operators", args.operators, 1, 2000),
                            ("--random", args.random, 0, 2000),
                            ("--varying", args.varying, 1, 500)):
        if not lo <= v <= hi:
            parser.error(f"{name}: {v} is outside [{lo}, {hi}]")
    if not 0.2 <= args.duration <= 120.0:
        parser.error(f"--duration: {args.duration!r} is outside [0.2, 120] s")
    if args.seed < 0:
        parser.error(f"--seed: {args.seed} is outside [0, inf)")
    if args.out is not None:
        try:
            check_output_file(args.out, "--out")
        except OutputPathError as exc:
            parser.error(str(exc))
    from analysis.operator_validation import validate_box, validate_passive

    results = []
    if args.campaign in ("box", "both"):
        cam = None if args.box_camera == "tick" else dict(sensor_period=10 / 300,
                                                          sensor_latency=10 / 300)
        results.append(call_or_exit(parser, validate_box, design=cam,
                                    margin=0.02 if cam is None else 0.005,
                                    n_random=args.random, n_each=args.varying,
                                    duration=args.duration, seed=args.seed))
    if args.campaign in ("passive", "both"):
        for name in args.designs:
            results.append(call_or_exit(parser, validate_passive, name,
                                        n_operators=args.operators,
                                        duration=args.duration, seed=args.seed))
    ok = all(r.stable_inside for r in results)
    tight = all(r.unstable_outside for r in results)
    doc = dict(sound=ok, tight=tight, campaigns=[r.to_dict() for r in results])
    text = dumps(doc)
    if args.out is not None:
        atomic_write_text(args.out, text + "\n", option="--out")
    if not ok:
        bad = [r.design.get("name", r.kind) for r in results if not r.stable_inside]
        msg = f"CERTIFIED DESIGN DESTABILISED in simulation: {', '.join(bad)}"
        print("validate_operators.py: " + msg, file=sys.stderr)
        if not args.json:
            print(msg)
    if args.json:
        print(text)
    else:
        for r in results:
            name = r.design.get("name")
            print((f"[{name}] " if name else "") + r.describe())
        print(("sound: every run inside the certified ranges decays" if ok else
               "NOT SOUND: a run inside a certified range does not decay") + "; " +
              ("tight: the worst operator found outside grows in every campaign" if tight
               else "NOT TIGHT: in " + ", ".join(
                   str(r.design.get("name", r.kind)) for r in results
                   if not r.unstable_outside) + " the worst operator found outside "
               "does not grow"))
    return 0 if ok else 1


if __name__ == "__main__":
    exit_main(main, "validate_operators.py")
