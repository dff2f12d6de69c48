#!/usr/bin/env python
"""Simulate the RCM cone or the sine path task with the guidance fixture.

Examples
--------
python scripts/simulate.py --task rcm --user perfect --k-d 0.5 --c-tau 0 \
    --revolutions 2 --json
python scripts/simulate.py --task path --user human
python scripts/simulate.py --task path --user perfect --k-d 0.3 --json
python scripts/simulate.py --task circle --fixture-param radius=0.02 --user perfect \
    --initial-error 1e-4 --duration 2

Every model keyword not given (``--k-d`` and ``--c-tau`` included) takes the
documented default of ``models.params.paper_design(task, user)``.  Beside the
run, the linear spectral radius of its design and a verdict
(:func:`analysis.check_run`): an unstable linearised design that does not
diverge is reported as a limit cycle (amplitude, frequency) or a bounded
unstable run, never as a plain "not diverged" (with ``--json``, a warning
on stderr says so too).

``--task`` may also name a fixture (a built-in with ``--fixture-param
KEY=VALUE``, or ``module:attribute``): the run is then the generic nonlinear
simulator driven by the fixture's geometry (``models.fixtures.simulate_fixture``:
either user: ``--user human`` is the canonical operator, with ``--human-gain``,
``--human-delay`` and the controller options; ``--initial-error`` on every error coordinate,
``--duration`` default 2 s), beside the linear spectral radius of the
design (``analysis.loop_spectral_radius`` of the fixture) and a verdict from
the error's peak-to-peak range over the last fifth of the run against the
first fifth; the paper simulator's other options are refused.
With ``--json`` exactly one JSON object is printed on stdout (a progress
bar, if any, goes to stderr).  Exit status 0 when the run was computed
(whatever the verdict); bad arguments exit with status 2 and a one-line
message naming the option.
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import math
import os
import re
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser, add_progress_option, add_task_arguments, progress_wanted, exit_main, task_from_args)
from models.simulate import simulate  # noqa: E402

# simulate() keyword -> command-line option
_OPTIONS = {
    "task": "--task", "user": "--user", "k_d": "--k-d", "c_tau": "--c-tau",
    "c": "--c", "force": "--force", "servo_period": "--servo-period",
    "servo_delay": "--servo-delay", "sensor_period": "--sensor-period",
    "sensor_latency": "--sensor-latency", "human_gain": "--human-gain",
    "human_delay": "--human-delay", "error_scale": "--error-scale",
    "duration": "--duration", "revolutions": "--revolutions", "seed": "--seed",
    "path": "--path", "initial_error": "--initial-error",
    "velocity_lag": "--velocity-lag", "joint_hold": "--joint-hold",
    "sensor_noise": "--sensor-noise", "divergence_bound": "--divergence-bound",
    "max_duration": "--max-duration", "force_filter_hz": "--force-filter-hz",
    "virtual_mass": "--virtual-mass",
    "velocity_bandwidth_hz": "--velocity-bandwidth-hz",
}


def _parser():
    p = Parser(prog="simulate.py", description=__doc__.split("\n")[0])
    add_task_arguments(p)
    p.add_argument("--user", required=True, choices=("perfect", "human"))
    p.add_argument("--k-d", type=float, dest="k_d",
                   help="closed-loop gain k_d of eq. (11), in [0, 1) "
                        "(default: paper_design)")
    p.add_argument("--c-tau", type=float, dest="c_tau",
                   help="non-preferred compliance c_tau, in [0, 1] "
                        "(default: paper_design)")
    p.add_argument("--c", type=float, help="admittance c (m/(N s); rad/(N m s))")
    p.add_argument("--force", type=float,
                   help="nominal push (N; torque N m for rcm)")
    p.add_argument("--servo-period", type=float, dest="servo_period",
                   help="servo period T (s)")
    p.add_argument("--servo-delay", type=float, dest="servo_delay",
                   help="servo delay (s, whole ticks)")
    p.add_argument("--sensor-period", type=float, dest="sensor_period",
                   help="sensor frame period (s, whole ticks)")
    p.add_argument("--sensor-latency", type=float, dest="sensor_latency",
                   help="sensor latency (s, whole frames)")
    p.add_argument("--human-gain", type=float, dest="human_gain",
                   help="operator corrective gain (N/m; N m/rad)")
    p.add_argument("--human-delay", type=float, dest="human_delay",
                   help="operator visuomotor delay (s, whole ticks)")
    p.add_argument("--error-scale", type=float, dest="error_scale",
                   help="measured-error unit per m (or rad)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--revolutions", type=float,
                   help="rcm: cone revolutions (default 3)")
    g.add_argument("--duration", type=float,
                   help="simulated time (s); path default: to the end point")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--path", choices=("sine", "line"),
                   help="path geometry (default sine; line with --canonical)")
    p.add_argument("--initial-error", type=float, default=0.0,
                   dest="initial_error",
                   help="initial signed error (m for path, rad for rcm)")
    p.add_argument("--velocity-lag", type=float, default=0.0, dest="velocity_lag",
                   help="first-order velocity-loop time constant (s)")
    p.add_argument("--force-filter-hz", type=float, dest="force_filter_hz",
                   help="force low-pass cut-off (Hz, first order; default none)")
    p.add_argument("--virtual-mass", type=float, dest="virtual_mass",
                   help="rendered mass of the admittance (kg; kg m^2 for rcm; "
                        "default 0)")
    p.add_argument("--velocity-bandwidth-hz", type=float,
                   dest="velocity_bandwidth_hz",
                   help="velocity-loop bandwidth (Hz; the lag 1/(2 pi f); not "
                        "with --velocity-lag)")
    p.add_argument("--joint-hold", choices=("joint", "twist"), dest="joint_hold",
                   help="rcm tick integration (default joint)")
    p.add_argument("--sensor-noise", type=float, default=0.0, dest="sensor_noise",
                   help="rms sensor noise (m or rad)")
    p.add_argument("--divergence-bound", type=float, dest="divergence_bound",
                   help="error bound of the diverged flag (m or rad)")
    p.add_argument("--max-duration", type=float, dest="max_duration",
                   help="path: longest run to the end point (s)")
    p.add_argument("--canonical", action="store_true",
                   help="canonical linear-model configuration")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object on stdout")
    add_progress_option(p)
    return p


def _option_of(message):
    """The command-line option a ValueError message of simulate() names."""
    m = re.match(r"\s*([a-z_]+)\s*[=: ]", message)
    if m and m.group(1) in _OPTIONS:
        return _OPTIONS[m.group(1)]
    for key, opt in sorted(_OPTIONS.items(), key=lambda kv: -len(kv[0])):
        if re.search(rf"\b{key}\b", message):
            return opt
    return None


def main(argv=None):
    parser = _parser()
    a = parser.parse_args(argv)
    kw = {k: getattr(a, k) for k in (
        "k_d", "c_tau", "c", "force", "servo_period", "servo_delay",
        "sensor_period", "sensor_latency", "human_gain", "human_delay",
        "error_scale", "duration", "revolutions", "path", "joint_hold",
        "divergence_bound", "max_duration", "force_filter_hz", "virtual_mass",
        "velocity_bandwidth_hz") if getattr(a, k) is not None}
    if a.seed < 0:
        parser.error(f"argument --seed: seed={a.seed} is outside [0, inf)")
    task = task_from_args(parser, a)
    if not isinstance(task, str):
        return _fixture_run(parser, a, task, kw)
    if a.joint_hold is not None and a.task != "rcm":
        parser.error(f"argument --joint-hold: joint_hold={a.joint_hold!r} is only "
                     f"used with --task rcm (the path task has no joint-space "
                     f"integration)")
    try:
        r = simulate(a.task, a.user, seed=a.seed, initial_error=a.initial_error,
                     velocity_lag=a.velocity_lag, sensor_noise=a.sensor_noise,
                     canonical=a.canonical,
                     progress=None if progress_wanted(a) else False, **kw)
    except ValueError as exc:
        msg = str(exc).splitlines()[0]
        opt = _option_of(msg)
        parser.error(f"argument {opt}: {msg}" if opt else msg)
    from analysis._cli import dumps
    from analysis.runcheck import check_run

    check = check_run(r)
    s = r.summary()
    out = dict(
        task=a.task, user=a.user,
        mean_error=s["mean_error"], rms_error=s["rms_error"],
        max_error=s["max_error"], final_error=s["final_error"],
        error_unit=s["error_unit"], duration_s=s["duration_s"],
        execution_time_s=s["execution_time"], growth=s["growth"],
        completed=s["completed"], diverged=s["diverged"],
        divergence_time_s=s["divergence_time_s"],
    )
    if a.task == "path":
        out.update(area_m2=s["area"], area_px=s["area_px"],
                   mean_distance_m=s["mean_distance"])
    else:
        out.update(revolutions=s["revolutions"])
    out.update(check.as_dict())
    out["parameters"] = {k: (float(v) if k != "seed" else int(v))
                         for k, v in r.params.items()}
    if a.json:
        if not check.linear_stable:  # stdout is the JSON: say it on stderr
            print(f"simulate.py: warning: {check.verdict}: {check.note}",
                  file=sys.stderr)
        print(dumps(out))
        return 0
    unit = s["error_unit"]
    k_d, c_tau = float(r.params["k_d"]), float(r.params["c_tau"])
    print(f"{a.task} task, {a.user} user, k_d={k_d:g}, c_tau={c_tau:g}: "
          f"{s['duration_s']:.3f} s simulated")
    print(f"  {check.verdict.upper().replace('_', ' ')}: {check.note}")
    print(f"  error ({unit}): mean {s['mean_error']:.4g}  rms {s['rms_error']:.4g}"
          f"  max {s['max_error']:.4g}  final {s['final_error']:.4g}")
    print(f"  execution time {s['execution_time']:.3f} s, growth "
          f"{s['growth']:.4g}, completed {s['completed']}")
    if a.task == "path":
        print(f"  area between tool and path {s['area_px']:.1f} px "
              f"({s['area'] * 1e6:.4g} mm^2), mean distance "
              f"{s['mean_distance'] * 1e3:.4g} mm")
    else:
        print(f"  revolutions {s['revolutions']:.3f}")
    if s["diverged"]:
        t = s["divergence_time_s"]
        print(f"  DIVERGED at t = {t:.3f} s" if t is not None and math.isfinite(t)
              else "  DIVERGED")
    return 0


#: Options of the paper simulator that the generic fixture simulator does not have.
_NOT_FOR_FIXTURES = ("revolutions", "path", "joint_hold", "max_duration")
#: Operator and controller options the generic fixture simulator takes.
_FIXTURE_EXTRAS = ("human_gain", "human_delay", "force_filter_hz", "virtual_mass",
                   "velocity_bandwidth_hz")


def _fixture_run(parser, a, fixture, kw):
    """``--task`` a fixture: models.fixtures.simulate_fixture (either user)."""
    import numpy as np

    from analysis._cli import dumps, task_json, task_text, task_units_line
    from analysis.spectral import loop_spectral_radius
    from models.fixtures import simulate_fixture
    from models.fixtures.registry import task_family

    name = task_text(fixture)
    if a.user != "human":
        for key in ("human_gain", "human_delay"):
            if key in kw:
                parser.error(f"argument {_OPTIONS[key]}: for --user human only "
                             f"(got --user {a.user})")
    for key in _NOT_FOR_FIXTURES:
        if key in kw:
            parser.error(f"argument {_OPTIONS[key]}: not used by the generic fixture "
                         f"simulator (--task {a.task}, {name})")
    for key, off, val in (("seed", 0, a.seed), ("velocity_lag", 0.0, a.velocity_lag),
                          ("sensor_noise", 0.0, a.sensor_noise),
                          ("canonical", False, a.canonical)):
        if val != off:
            parser.error(f"argument {_OPTIONS.get(key, '--' + key.replace('_', '-'))}: "
                         f"not used by the generic fixture simulator (--task {a.task}, "
                         f"{name})")
    duration = kw.pop("duration", 2.0)
    bound = kw.pop("divergence_bound", None)
    model = {k: v for k, v in kw.items() if k in (
        "k_d", "c_tau", "c", "force", "servo_period", "servo_delay", "sensor_period",
        "sensor_latency", "error_scale")}
    extras = {k: kw[k] for k in _FIXTURE_EXTRAS if k in kw}
    try:
        run = simulate_fixture(fixture, duration=duration,
                               initial_error=[a.initial_error] * fixture.m,
                               divergence_bound=bound, user=a.user, **model, **extras)
        design = {k: v for k, v in run.keywords.items() if k in (
            "k_d", "c_tau", "c", "force", "servo_period", "servo_delay", "sensor_period",
            "sensor_latency", "error_scale")}
        linear = dict(design, **extras)
        if a.user == "human":  # the simulator's defaults: the cooperative design's
            from models.params import paper_design

            hk = paper_design(task_family(fixture), "human")
            linear.setdefault("human_gain", hk["human_gain"])
            linear.setdefault("human_delay", hk["human_delay"])
        rho_a, _, lv = loop_spectral_radius(fixture, a.user, verdict=True, **linear)
        rho = float(np.max(rho_a))
        linear_proved = bool(np.all(lv.proved))
        linear_stable = bool(np.all(lv.stable))
    except ValueError as exc:
        msg = " ".join(str(exc).split())
        opt = _option_of(msg)
        parser.error(f"argument {opt}: {msg}" if opt else msg)
    err = np.abs(run.error).max(axis=1)
    n5 = max(2, len(run.error) // 5)
    early = float(np.ptp(run.error[:n5], axis=0).max())
    late = float(np.ptp(run.error[-n5:], axis=0).max())
    ratio = late / early if early > 0 else (0.0 if late == 0 else math.inf)
    if run.diverged:
        verdict = "diverged"
    elif not linear_stable:
        # never "settled": a limit cycle of the law's nonlinearity, or growth
        # too slow for the run, keeps an unstable design bounded
        verdict = "growing" if ratio > 1.0 else "bounded_unstable"
    elif early == 0 and late == 0:
        verdict = "at_rest"
    else:
        verdict = "settled" if ratio < 1.0 else "not_settled"
    note = (f"linear spectral radius {rho:.6f} ({'stable' if linear_stable else 'UNSTABLE'}"
            + ("" if linear_proved else ", not proved: no certificate holds") + ");"
            f" error range over the last fifth / the first fifth {ratio:.3g}")
    if verdict == "bounded_unstable":
        note += (" (the linearised design is UNSTABLE; the run stays bounded: a limit "
                 "cycle of the law's nonlinearity, or growth too slow for this duration)")
    unit = "rad" if task_family(fixture) == "rcm" else "m"
    out = dict(task=task_json(fixture), user=a.user, simulator="models.fixtures."
               "simulate_fixture", verdict=verdict, note=note, linear_spectral_radius=rho,
               linear_stable=linear_stable, linear_proved=linear_proved,
               range_ratio_late_early=ratio,
               diverged=bool(run.diverged), divergence_time_s=run.divergence_time,
               duration_s=float(run.time[-1]), error_unit=unit,
               error_start=run.error[0].tolist(), error_end=run.error[-1].tolist(),
               max_error=float(err.max()), final_error=float(err[-1]),
               parameters={k: (None if v is None else float(v))
                           for k, v in linear.items()})
    if a.json:
        if not linear_stable or run.diverged:
            print(f"simulate.py: warning: {verdict}: {note}", file=sys.stderr)
        print(dumps(out))
        return 0
    print(f"{name}, {a.user} user, k_d={design['k_d']:g}, c_tau={design['c_tau']:g}: "
          f"{run.time[-1]:.3f} s simulated (generic fixture simulator)")
    print(f"  {task_units_line(fixture)}")
    print(f"  {verdict.upper().replace('_', ' ')}: {note}")
    print(f"  |error| ({unit}): start {err[0]:.4g}  max {err.max():.4g}  final {err[-1]:.4g}")
    if run.diverged:
        print(f"  DIVERGED at t = {run.divergence_time:.3f} s")
    return 0


if __name__ == "__main__":
    exit_main(main, "simulate.py")
