"""Passivity of the fixture as felt at the operator's hand (issue 13).

Is the design coupled-stable with every passive operator (positive
realness of the hand port, Colgate-Hogan), or with every operator of at
least a given damping?  Every option not given takes
models.params.paper_design(task, user).  Example::

    python scripts/passivity.py --task path --user human --json

Exit status
-----------
0  the result was computed (passive or not: a port that is not certified
   prints NOT CERTIFIED on its first line and on stderr);
2  invalid options (one line on stderr naming the option).
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    build_parser, call_or_exit, design_from_args, dumps, exit_main, task_text)
from analysis.passivity import passivity  # noqa: E402


def _fmt(x, spec=".6g"):
    return "-" if x is None or x != x else format(x, spec)


def main(argv=None):
    parser = build_parser(
        "passivity.py",
        "Passivity of the hand port (hand force to hand velocity, fixture "
        "active) and coupled stability with every passive operator.",
        k_d=True,
        epilog="exit status: 0 computed (NOT CERTIFIED on the first line and on "
               "stderr when the port is not certified); 2 invalid options.",
        json_help="print one JSON object: passive, certified, damping_margin, "
                  "certified_damping, kd_max, criterion, frequency_response, ...; "
                  "null means infinite or undefined")
    parser.add_argument("--direction", choices=("normal", "preferred"),
                        default="normal",
                        help="normal: along the fixture's error direction (default); "
                             "preferred: along D")
    parser.add_argument("--operator-damping", type=float, default=0.0,
                        metavar="B",
                        help="certify operators with at least this damping (N s/m; "
                             "N m s/rad on the cone; default 0: every passive operator)")
    parser.add_argument("--n-freq", type=int, default=1025, metavar="N",
                        help="frequencies of the circle check (16-100000, default 1025)")
    parser.add_argument("--lmi", action="store_true",
                        help="also solve the KYP LMI for the damping margin (cvxpy, "
                             "Clarabel): a cross-check of the pencil's number")
    parser.add_argument("--scan-controller", action="store_true",
                        help="also scan the force filter cut-off (0.1-1000 Hz), the "
                             "virtual mass (0.01-100) and the velocity-loop bandwidth "
                             "(0.1-1000 Hz) for the criterion (grids of 25 values)")
    parser.add_argument("--z-width", metavar="PNG", default=None,
                        help="also write the Z-width figure (arm mass 0.05-5 kg against "
                             "arm stiffness 10-2000 N/m, 21 x 21, at this k_d and "
                             "--arm-damping, default 6.45 N s/m; human user)")
    args = parser.parse_args(argv)
    if not (args.operator_damping >= 0.0 and args.operator_damping < float("inf")):
        parser.error(f"--operator-damping: operator_damping={args.operator_damping!r} "
                     f"must be finite and >= 0")
    if not 16 <= args.n_freq <= 100_000:
        parser.error(f"--n-freq: n_freq={args.n_freq} must be in [16, 100000]")
    task, user, kw = design_from_args(parser, args, k_d=True)
    r = call_or_exit(parser, passivity, task, user, direction=args.direction,
                     operator_damping=args.operator_damping, n_freq=args.n_freq,
                     scan_controller=args.scan_controller, lmi=args.lmi, **kw)
    word = "certified" if r.certified else "NOT CERTIFIED"
    if args.z_width:
        from analysis._cli import atomic_savefig
        from analysis.zwidth import plot_z_width, z_width_map

        zkw = {k: v for k, v in kw.items() if k not in ("arm_mass", "arm_stiffness",
                                                          "arm_damping")}
        damping = kw.get("arm_damping") or 6.45
        z = call_or_exit(parser, z_width_map, task, user, arm_damping=damping,
                         arm_stiffness=(10.0, 2000.0, 21), arm_mass=(0.05, 5.0, 21), **zkw)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        axes = plot_z_width(z)
        try:
            atomic_savefig(axes[0].figure, args.z_width, dpi=110)
        except (OSError, ValueError) as exc:
            parser.error(f"--z-width: cannot write {args.z_width!r}: {exc}")
        plt.close(axes[0].figure)
    if not r.certified:
        print(f"passivity.py: NOT CERTIFIED: {task_text(task)}/{user} {r.direction}: {r.reason}",
              file=sys.stderr)
    if args.json:
        print(dumps(dict(verdict=word, **r.to_dict())))
        return 0
    u = r.units
    if not r.certified:
        print(f"NOT CERTIFIED: {task_text(task)}/{user} {r.direction}: {r.reason}")
    else:
        print(f"{task_text(task)}/{user} {r.direction}, k_d = {kw['k_d']:g}: certified "
              f"({r.reason})")
    print(f"  passive (every passive operator)  {r.passive}")
    print(f"  damping margin                    {_fmt(r.damping_margin)} {u['damping']} "
          f"(circle condition; <= 0 when passive)")
    if r.damping_margin_bounds:
        lo, hi = r.damping_margin_bounds
        print(f"  damping margin bracket            [{lo:.10g}, {hi:.10g}] {u['damping']} "
              f"(proved at the upper end)")
    if r.kyp:
        print(f"  KYP LMI damping margin            {_fmt(r.kyp['b'], '.10g')} "
              f"({r.kyp['status']}, cross-check)")
    print(f"  certified operator damping        {_fmt(r.certified_damping)} {u['damping']}")
    kdb = "" if not r.kd_max_bounds or r.kd_max_bounds[1] is None else \
        f" (fails at {r.kd_max_bounds[1]:.10g})"
    print(f"  kd_max                            {_fmt(r.kd_max, '.10g') if r.kd_max else '-'}{kdb}")
    if r.witness_frequency is not None:
        print(f"  fails at                          {r.witness_frequency:.6g} rad/s")
    print(f"  rendered damping, stiffness       {_fmt(r.rendered_damping)} {u['damping']}, "
          f"{_fmt(r.rendered_stiffness)} {u['stiffness']} (at {r.fit_frequency:.3g} rad/s)")
    print(f"  port spectral radius (hand free)  {r.spectral_radius:.6f}")
    if r.controller_scan:
        fs, vs = r.controller_scan["force_filter_hz"], r.controller_scan["virtual_mass"]
        def _b(sc):
            bb = sc.get("bounds")
            return "" if not bb else f", boundary in [{min(bb):.6g}, {max(bb):.6g}]"
        print(f"  smallest certified force filter   {_fmt(fs['min'])} Hz "
              f"({sum(fs['certified'])} of {len(fs['grid'])} grid values certified{_b(fs)})")
        print(f"  largest certified virtual mass    {_fmt(vs['max'])} "
              f"({sum(vs['certified'])} of {len(vs['grid'])} grid values certified{_b(vs)})")
        ws = r.controller_scan["velocity_bandwidth_hz"]
        print(f"  smallest certified velocity loop  {_fmt(ws['min'])} Hz "
              f"({sum(ws['certified'])} of {len(ws['grid'])} grid values certified{_b(ws)})")
    print(f"  method: {r.method}")
    print(f"  criterion: {r.criterion['name']}")
    print(f"  proof: {r.proof}")
    return 0


if __name__ == "__main__":
    exit_main(main, "passivity.py")
