"""Exact stable k_d set of any fixture, and a run of the generic simulator.

``--task`` names a built-in fixture (``line, plane, circle, sphere, point,
cone, sine``; ``rcm`` and ``path`` are the paper's two) with
``--fixture-param KEY=VALUE`` (repeatable; ``center=0,0.01`` for a vector),
or ``module:attribute`` for a user's own fixture (an instance, or a class or
function called with the parameters).  Options not given take
models.params.paper_design of the fixture's family (the cone's for
orientation fixtures, the path's otherwise).  The set is
analysis.fixture_stability.fixture_stable_kd_intervals (exact for the linear
model; scope in symbolic/fixture_plants.py); ``--simulate K_D`` also runs the
nonlinear simulator (models.fixtures.simulate_fixture, perfect user) for
``--duration`` s from ``--initial-error`` and prints the error at the start
and the end; ``--validate`` checks the linear boundary with the nonlinear
simulator (analysis.fixture_stability.validate_fixture_boundary: runs at
``(1 -/+ 0.1) k*``, the error's late/early range below 1 inside and above 1
outside).  Exit 0 when computed (1 with ``--validate`` when the simulator
disagrees), 2 for bad options.  Example::

    python scripts/fixture_kd.py --task circle --fixture-param radius=0.02 --json
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import dumps, exit_main  # noqa: E402

_KEYS = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
         "sensor_latency", "error_scale", "human_gain", "human_delay")


def _parser():
    p = argparse.ArgumentParser(prog="fixture_kd.py", description=__doc__.split("\n")[0])
    p.add_argument("--task", required=True,
                   help="built-in fixture name or module:attribute")
    p.add_argument("--fixture-param", action="append", default=[], metavar="KEY=VALUE",
                   help="a parameter of the fixture (repeatable)")
    p.add_argument("--user", choices=("perfect", "human"), default="perfect")
    for key in _KEYS:
        p.add_argument("--" + key.replace("_", "-"), type=float, default=None)
    p.add_argument("--simulate", type=float, default=None, metavar="K_D",
                   help="also run the generic simulator at this k_d (perfect user)")
    p.add_argument("--duration", type=float, default=1.0, help="simulated time, s")
    p.add_argument("--initial-error", type=float, default=1e-4,
                   help="initial error along every error coordinate (m, or rad)")
    p.add_argument("--validate", action="store_true",
                   help="check the first stable piece's upper end with the nonlinear "
                        "simulator at (1 -/+ 0.1) k* (perfect user, 3 s runs from 1e-7); "
                        "exit 1 when it disagrees")
    p.add_argument("--json", action="store_true", help="print JSON")
    return p


def main(argv=None):
    parser = _parser()
    args = parser.parse_args(argv)
    from analysis.fixture_stability import fixture_stable_kd_intervals
    from models.fixtures import resolve_fixture, simulate_fixture
    from models.fixtures.registry import parse_fixture_params
    from models.params import paper_design
    from symbolic.fixture_plants import unit_family

    try:
        fixture = resolve_fixture(args.task, parse_fixture_params(args.fixture_param))
    except ValueError as exc:
        parser.error(str(exc))
    kw = {k: v for k, v in paper_design(unit_family(fixture), args.user).items() if k in _KEYS}
    for key in _KEYS:
        if getattr(args, key) is not None:
            kw[key] = getattr(args, key)
    if args.user == "perfect":
        kw.pop("human_gain")
        kw.pop("human_delay")
    try:
        st = fixture_stable_kd_intervals(fixture, args.user, **kw)
        run = None
        if args.simulate is not None:
            if args.user != "perfect":
                raise ValueError("--simulate runs the perfect user only (use --user perfect)")
            run = simulate_fixture(fixture, duration=args.duration, k_d=args.simulate,
                                   initial_error=[args.initial_error] * fixture.m,
                                   **{k: v for k, v in kw.items()})
        check = None
        if args.validate:
            from analysis.fixture_stability import validate_fixture_boundary

            if args.user != "perfect":
                raise ValueError("--validate runs the perfect user only (use --user perfect)")
            if not st.intervals or not math.isfinite(st.intervals[0][1]) \
                    or st.intervals[0][1] >= 1:
                raise ValueError(f"--validate: no finite stable boundary below 1 to check "
                                 f"({st.intervals})")
            check = validate_fixture_boundary(fixture, st.intervals[0][1], **kw)
    except (ValueError, NotImplementedError) as exc:
        parser.error(str(exc))
    if args.json:
        out = {"task": args.task, "fixture": repr(fixture), "user": args.user,
               "parameters": kw, "stable_set": st.to_dict()}
        if run is not None:
            out["simulation"] = {"k_d": args.simulate, "diverged": run.diverged,
                                 "error_start": run.error[0].tolist(),
                                 "error_end": run.error[-1].tolist()}
        if check is not None:
            out["validation"] = check
        print(dumps(out))
        return 0 if check is None or check["agrees"] else 1
    from analysis.stability.results import format_end

    pieces = ", ".join(f"[{format_end(lo, '.6g', 'lo')}, {format_end(hi, '.6g', 'hi')})"
                       for lo, hi in st.intervals)
    from analysis.coupled import is_coupled
    from symbolic.fixture_derive import frozen_note

    loop = (f"a coupled {fixture.m} x {fixture.m} loop" if is_coupled(fixture, args.user)
            else f"m = {fixture.m} decoupled copies")
    print(f"{fixture.name}/{args.user}: stable k_d pieces {pieces or 'none: NO STABLE k_d'} "
          f"({st.method}; {loop}){'' if st.certified else ' (NOT certified)'}")
    frozen = frozen_note(fixture)
    if frozen:
        print(frozen)
    if run is not None:
        print(f"simulated k_d = {args.simulate:g}: |e| {abs(run.error[0]).max():.3g} -> "
              f"{abs(run.error[-1]).max():.3g} in {run.time[-1]:.3g} s"
              f"{' (DIVERGED)' if run.diverged else ''}")
    if check is not None:
        print(f"simulator at k_d = {check['inside']:.6g} (inside): error range late/early "
              f"{check['ratio_inside']:.3g}; at {check['outside']:.6g} (outside): "
              f"{check['ratio_outside']:.3g}: "
              + ("agrees with the linear boundary" if check["agrees"] else
                 "DISAGREES with the linear boundary"))
        return 0 if check["agrees"] else 1
    return 0


if __name__ == "__main__":
    exit_main(main)
