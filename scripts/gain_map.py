"""Gain maps of the fixture: stability, spectral radius, convergence time.

Run with no options, it makes the maps of both paper tasks in both modes
(rcm/path x perfect/human) on the documented defaults
(:func:`models.params.paper_design`): force on x (a quarter to three times
the paper's force), k_d on y ([0.01, 0.9999] logit-spaced on a logit scale
for the cone, whose boundary is near 1; [0, 0.4] for the path), 200 x 200
cells each, with the exact stability boundary, the paper's design point and
one colour scale of t100 shared by the maps of the run.  Files, written atomically into ``--out`` (default
``out/``), per map ``gain_map_<task>_<user>``:

``.png``             the convergence-time map with the boundary;
``.csv``             every cell (x, y, stable, spectral radius, t100, proved);
``_boundary.json``   the exact stable pieces in y at each x, the map's method
                     and its cells whose verdict is not proved (``not_proved``:
                     count, the first 100 cells' ``[x, y]``).

A cell's verdict is proved when its certified spectral radius is farther
from 1 than its certified error (1e-9 max(1, rho)), or a certified count of
the zeros inside the unit circle decided it, or its loop has the exact root
``z = 1`` (``k_d = 0`` without operator feedback); ``--method eigvals`` and
loops without closed-form coefficients prove nothing.  The line printed
per map says "N not proved" when N > 0 (and "design point not proved"),
the figure marks those cells with small crosses.

``--json`` prints one JSON object on stdout: for a single map (``--task``
and ``--user`` given) ``{"x_name", "y_name", "boundary": [{"x": value,
"pieces": [[lo, hi], ...]}, ...], "paper_point", "paper_point_stable",
"paper_point_spectral_radius", "paper_point_in_map", "paper_point_proved",
"method", "not_proved": {"count", "of", "cells", "listed"}, ...}``; for several
maps ``{"maps": {"<task>_<user>": {...the same...}, ...}}``.  Infinite
piece ends (an unbounded force) are ``null``.  The axes are any two
keywords of the model (``--x NAME LO HI N``, NAME one of
:data:`analysis.gainmap.AXES`).  A design point (the star) that is
unstable or outside the map is reported: a WARNING line per map (stderr
with ``--json``), its legend label, or a note on the figure.  Exit status 0
when the maps were computed, 2 for bad options.

A range LO:HI of the operator (``--arm-mass 0.5:1.5``, ``--arm-damping``,
``--arm-stiffness``, ``--human-gain``, ``--human-delay``) makes each map one
for every operator in the box (analysis.boxmap): the boundary (a k_d axis
as y) is the robust k_d set at each column, certified by the Edge Theorem
on the tick-rate loop or NOT certified (sampled operators) on the lifted
camera loop; a cell is the worst spectral radius over the box's vertices and
centre and is stable only inside that set.  The JSON then has ``box``,
``certified`` and ``box_note``, the figure's title says certified or not.

``--replot CSV`` draws the figure of a saved map (the CSV and the
``_boundary.json`` beside it) into ``--out`` without computing anything;
its line says the same "N not proved" as the run that wrote the files.

Examples::

    python scripts/gain_map.py --out out
    python scripts/gain_map.py --replot out/gain_map_path_human.csv --out figs
    python scripts/gain_map.py --task path --user human \\
        --x human_gain 0 1000 120 --y k_d 0 0.3 120 --force 3 --json
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import functools
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

# Small dense eigenvalue problems: one BLAS thread per process (the maps run
# in up to two processes on the two cores instead).  A user's setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    FIXTURE_PARAM_HELP,
    TASK_HELP,
    Parser,
    add_model_options,
    add_progress_option,
    counted_call,
    dumps,
    model_keywords,
    name_option,
    option_for,
    out_or_exit,
    progress_bar,
    progress_wanted,
    exit_main,
    fill_slot,
    read_slots,
    say,
    shared_counter,
    shared_slots,
    task_from_args,
    task_text,
    worker_pool,
)
from analysis.gainmap import (  # noqa: E402
    AXES, MAX_AXIS_CELLS, MAX_CELLS, gain_map, shared_time_range)
from analysis.mapfiles import (  # noqa: E402
    boundary_view, combine_time_ranges, gain_map_paths, map_boundary, map_cells_with_csv,
    map_with_tables, time_range_of, warm_up_figures, with_boundary,
    write_gain_map_boundary_json, write_gain_map_png, write_gain_map_tables)
from analysis.io import OutputSet  # noqa: E402
from models.fixtures.registry import task_family  # noqa: E402
from models.params import TASKS, USERS, paper_design  # noqa: E402
from symbolic.cache import prepare  # noqa: E402

DEFAULT_N = 200
#: Cells per axis of the default --z-width axes (the passive servo-rate map
#: is one coupled eigenvalue problem per cell).
ZW_N = 25


def default_axes(task, user, n=DEFAULT_N):
    """Default (x, y) axes of a map: force and k_d around the paper design,
    ``n`` cells each.

    The cone's k_d axis is [0.01, 0.9999], logit-spaced (:func:`default_spacing`):
    its boundary 0.9967 is then in the upper fifth, not a hairline at the
    top edge; the path's is uniform over [0, 0.4].
    """
    F0 = paper_design(task, user)["force"]
    if task_family(task) == "rcm":
        return ("force", 0.25 * F0, 3.0 * F0, n), ("k_d", 0.01, 0.9999, n)
    return ("force", 0.25 * F0, 3.0 * F0, n), ("k_d", 0.0, 0.4, n)


def default_spacing(task, y):
    """``y_spacing`` of a default map: logit for the cone's k_d axis."""
    return "logit" if task_family(task) == "rcm" and y[0] == "k_d" and y[1] > 0 \
        else "linear"


def _axis(text_values, option, parser):
    name, lo, hi, n = text_values
    if name not in AXES:
        parser.error(f"{option}: NAME={name!r} is not one of {', '.join(AXES)}")
    try:
        return (name, float(lo), float(hi), int(n))
    except ValueError:
        parser.error(f"{option}: LO and HI must be numbers and N an integer, "
                     f"got {lo!r} {hi!r} {n!r}")


def build_parser():
    p = Parser(
        prog="gain_map.py",
        description="Gain maps (stable, spectral radius, convergence time) of the "
                    "paper's fixtures, with the exact stability boundary.")
    p.add_argument("--task", metavar="TASK",
                   help="one task (default: both paper tasks): " + TASK_HELP)
    p.add_argument("--fixture-param", action="append", default=[], dest="fixture_param",
                   metavar="KEY=VALUE", help=FIXTURE_PARAM_HELP)
    p.add_argument("--user", choices=USERS, help="one user (default: both)")
    p.add_argument("--x", nargs=4, metavar=("NAME", "LO", "HI", "N"),
                   help=f"x axis (NAME one of {', '.join(AXES)}; SI units); "
                        "default force over 0.25-3 x the paper force, N=200")
    p.add_argument("--y", nargs=4, metavar=("NAME", "LO", "HI", "N"),
                   help="y axis; default k_d over [0.01, 0.9999] logit-spaced (rcm) or "
                        "[0, 0.4] (path)")
    p.add_argument("--y-spacing", choices=("auto", "linear", "logit"), default="auto",
                   dest="y_spacing",
                   help="spacing of the y values: logit (a k_d axis with LO > 0, uniform "
                        "in ln(k_d/(1-k_d)), drawn on a logit scale), linear, or auto "
                        "(default: logit for the cone's default k_d axis, else linear)")
    p.add_argument("--n", type=int, default=DEFAULT_N,
                   help=f"cells per side of the default axes, in [2, {MAX_AXIS_CELLS}] "
                        f"(default {DEFAULT_N}; --x and --y give their own N; at most "
                        f"{MAX_CELLS} cells a map)")
    add_model_options(p, k_d=True, arm=True, ranges=True)
    p.add_argument("--method", choices=("auto", "eigvals", "polynomial"), default="auto",
                   help="spectral-radius method (default auto)")
    p.add_argument("--out", default="out", help="output directory (default out/)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with the boundary on stdout")
    p.add_argument("--z-width", action="store_true", dest="z_width",
                   help="the operator's Z-width picture instead (needs --task and "
                        "--user human): arm mass (y) against arm stiffness (x) at the "
                        "design's k_d (--k-d), for the model's arm and a passive arm at the "
                        "servo rate (analysis.zwidth), with the verdict for every arm in "
                        "0.5-3 kg x 100-1000 N/m (analysis.robust); default axes "
                        f"arm_stiffness 10 2000 {ZW_N}, arm_mass 0.05 5 {ZW_N} (at most "
                        "400 each); files z_width_<task>_<user>.png/.csv/.json")
    p.add_argument("--replot", metavar="CSV", default=None,
                   help="draw the figure of a saved map (its CSV and the _boundary.json "
                        "beside it, unproved cells marked) into --out, without computing")
    add_progress_option(p)
    p.add_argument("--workers", type=int, default=None,
                   help="processes for several maps (default: up to 2, one map "
                        "per process; 1 runs them in this process)")
    return p


def _z_width(parser, args):
    """``--z-width``: analysis.zwidth's two maps, its figure, CSV and JSON."""
    from analysis.zwidth import plot_z_width, z_width_box, z_width_map

    if args.task not in ("rcm", "path") or args.user != "human":
        parser.error(f"--z-width needs --task rcm or path (got {args.task!r}) and --user "
                     f"human (got {args.user!r}; the arm is the operator's)")
    if getattr(args, "fixture_param", None):
        parser.error("--fixture-param: --z-width takes the paper's tasks rcm and path")
    kw = model_keywords(args)
    ranged = [k for k, v in kw.items() if isinstance(v, tuple)]
    if ranged:
        parser.error(f"{option_for(ranged[0])}: --z-width takes single values (its axes "
                     f"are the arm's mass and stiffness)")
    axes = {}
    for opt, given, name, default in (("--x", args.x, "arm_stiffness", (10.0, 2000.0)),
                                      ("--y", args.y, "arm_mass", (0.05, 5.0))):
        if given is None:
            axes[name] = (*default, ZW_N)
            continue
        ax = _axis(given, opt, parser)
        if ax[0] != name:
            parser.error(f"{opt}: NAME={ax[0]!r}; --z-width has {name} on "
                         f"{opt[2:]} (--x arm_stiffness LO HI N --y arm_mass LO HI N)")
        axes[name] = ax[1:]
    for k in ("arm_mass", "arm_stiffness"):
        if k in kw:
            parser.error(f"{option_for(k)} is a --z-width axis; drop it")
    damping = kw.pop("arm_damping", 6.45)
    k_d = kw.pop("k_d", None)
    stem = f"z_width_{args.task}_{args.user}"
    files = [f"{stem}.png", f"{stem}.csv", f"{stem}.json"]
    try:  # every check before any work: a 2 x 2 map is cheap
        z_width_map(args.task, "human", k_d=k_d, arm_damping=damping,
                    arm_stiffness=(*axes["arm_stiffness"][:2], 2),
                    arm_mass=(*axes["arm_mass"][:2], 2), **kw)
    except (ValueError, TypeError) as exc:
        parser.error(name_option(exc))
    outputs = out_or_exit(parser, OutputSet, args.out, "z_width", files=files)
    with outputs:
        t0 = time.perf_counter()
        z = z_width_map(args.task, "human", k_d=k_d, arm_damping=damping,
                        arm_stiffness=tuple(axes["arm_stiffness"]),
                        arm_mass=tuple(axes["arm_mass"]), **kw)
        box = z_width_box(z)
        seconds = time.perf_counter() - t0
        axs = plot_z_width(z, box=box)
        import matplotlib.pyplot as plt

        try:
            outputs.savefig(files[0], axs[0].figure, dpi=110)
        finally:
            plt.close(axs[0].figure)
        outputs.write_text(files[1], z.csv_text())
        js = z.to_dict()
        s = box["stable_set"].to_dict()
        js["literature_box"] = {"box": {k: list(v) for k, v in box["box"].items()},
                                "stable": box["stable"], "certified": box["certified"],
                                "intervals": s["intervals"], "method": s["method"],
                                "worst": s.get("worst"), "label": box["label"]}
        js["seconds"] = round(seconds, 3)
        js["files"] = {ext: outputs.final(f) for ext, f in zip(("png", "csv", "json"), files)}
        outputs.write_text(files[2], dumps(js, indent=1) + "\n")
    if args.json:
        print(dumps(js))
        return 0
    say(f"{args.task}/human Z-width at k_d = {z.k_d:g}, arm damping {damping:g} N s/m: "
        f"{z.arm_stiffness.size} x {z.arm_mass.size} cells, model's arm "
        f"{z.model_stable.mean():.0%} stable, passive servo-rate arm "
        f"{z.servo_rate_stable.mean():.0%} stable (not proved: eigenvalues)"
        + (f", model's arm: {js['model_not_proved']} cells not proved"
           if js["model_not_proved"] else "") + f", {seconds:.1f} s -> "
        f"{', '.join(js['files'].values())}")
    say(f"  {box['label']}")
    if not z.passivity.passive:
        say(f"  hand port NOT positive real: {z.passivity.reason}")
    return 0


def _replot(parser, args):
    """``--replot CSV``: the figure of a saved map into ``--out`` (no computing)."""
    from analysis.mapfiles import read_gain_map

    given = [opt for opt, v in (("--task", args.task), ("--user", args.user), ("--x", args.x),
                                ("--y", args.y), ("--z-width", args.z_width)) if v]
    if given or model_keywords(args):
        parser.error(f"--replot: draws the figure of saved files only (drop "
                     f"{given[0] if given else 'the model options'})")
    try:
        m = read_gain_map(args.replot)
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        parser.error(f"--replot: {args.replot!r} is not a saved gain map with its "
                     f"_boundary.json ({type(exc).__name__}: {' '.join(str(exc).split())})")
    stem = os.path.basename(args.replot)[:-len(".csv")]
    outputs = out_or_exit(parser, OutputSet, args.out, "gain_map_replot",
                          files=[f"{stem}.png"])
    with outputs:
        outputs.path(f"{stem}.png")
        write_gain_map_png(m, outputs.staging, stem)
    png = outputs.final(f"{stem}.png")
    if args.json:
        print(dumps(dict(m.boundary_dict(), csv=args.replot, png=png)))
    else:
        say(f"{task_text(m.task)}/{m.user}: {m.summary()} -> {png} (from {args.replot})")
    return 0


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.replot is not None:
        return _replot(parser, args)
    if args.z_width:
        return _z_width(parser, args)
    if args.task is None and args.fixture_param:
        parser.error(f"--fixture-param {args.fixture_param[0]!r}: needs --task (a fixture)")
    tasks = [task_from_args(parser, args)] if args.task else list(TASKS)
    users = [args.user] if args.user else list(USERS)
    fixed_all = model_keywords(args)
    if not 2 <= args.n <= MAX_AXIS_CELLS:
        parser.error(f"--n: n={args.n} is outside [2, {MAX_AXIS_CELLS}] "
                     f"(analysis.gainmap.MAX_AXIS_CELLS)")
    plans = []
    for task in tasks:
        for user in users:
            dx, dy = default_axes(task, user, args.n)
            x = _axis(args.x, "--x", parser) if args.x else dx
            y = _axis(args.y, "--y", parser) if args.y else dy
            fixed = {k: v for k, v in fixed_all.items() if k not in (x[0], y[0])}
            fixed["y_spacing"] = (args.y_spacing if args.y_spacing != "auto"
                                  else "linear" if args.y else default_spacing(task, y))
            clash = [k for k in fixed_all if k in (x[0], y[0])]
            if clash:
                parser.error(f"{option_for(clash[0])} is a map axis; drop it or "
                             f"choose another axis")
            plans.append((task, user, x, y, fixed))
    workers = args.workers
    if workers is None:
        workers = min(2, os.cpu_count() or 1, len(plans))
    elif workers < 1:
        parser.error(f"--workers={workers} is outside [1, inf)")
    workers = min(workers, len(plans))
    if workers > 1 and not isinstance(tasks[0], str) and not _pickles(tasks[0]):
        workers = 1  # a fixture that does not pickle (a lambda in it): this process
    if workers > 1:
        # the derivations missing from the disk cache, one per worker in
        # parallel, before the checks below need them in this process
        with worker_pool(workers) as pool:
            prepare([p[:2] for p in plans if isinstance(p[0], str)], pool)
    for task, user, x, y, fixed in plans:
        # validate everything before any work: a 2 x 2 map is cheap
        try:
            for name, ax, opt in ((x[0], x, "--x"), (y[0], y, "--y")):
                if not 2 <= ax[3] <= MAX_AXIS_CELLS:
                    raise ValueError(f"{opt[2:]}: n={ax[3]} is outside "
                                     f"[2, {MAX_AXIS_CELLS}] (analysis.gainmap."
                                     f"MAX_AXIS_CELLS)")
            if x[3] * y[3] > MAX_CELLS:
                raise ValueError(f"x: n={x[3]} times y: n={y[3]} is {x[3] * y[3]} cells "
                                 f"(allowed: at most {MAX_CELLS}, analysis.gainmap."
                                 f"MAX_CELLS)")
            gain_map(task, user, x=x[:3] + (2,), y=y[:3] + (2,), boundary=False,
                     method="eigvals", **fixed)
        except (ValueError, TypeError) as exc:
            parser.error(_axis_option(str(exc), task, user, x, y, args))
        if args.method == "polynomial" or (args.method == "auto"
                                           and not isinstance(task, str)):
            # the chosen method must apply to this map (polynomial has no
            # closed form for every design): refused here, not mid-run.  Not
            # for "auto" on a paper task (its 2 x 2 map cost 5-90 ms): auto
            # takes the eigenvalue route where there is no closed form, and
            # the closed form validates the points as plant_arrays does (the
            # eigvals map above; 146 option and axis combinations of the four
            # paper loops checked: auto raised on none eigvals accepts)
            try:
                gain_map(task, user, x=x[:3] + (2,), y=y[:3] + (2,), boundary=False,
                         method=args.method, **fixed)
            except ValueError as exc:
                parser.error(f"--method={args.method!r} does not apply to "
                             f"{task_text(task)}/{user} ({' '.join(str(exc).split())}); use "
                             f"--method auto or eigvals")
    stems = [f"gain_map_{_slug(task)}_{user}" for task, user, *_ in plans]
    files = [f"{st}{ext}" for st in stems for ext in (".png", ".csv", "_boundary.json")]
    # checked (and created) before any work; the maps' files are committed
    # together at the end, the manifest gain_map.manifest.json last
    outputs = out_or_exit(parser, OutputSet, args.out, "gain_map", files=files)
    total = sum(x[3] * y[3] * _operators(task, user, fixed)
                for task, user, x, y, fixed in plans)
    maps = {}
    with outputs, progress_bar(progress_wanted(args), total=total, unit="cell",
                               unit_scale=True, desc="gain maps") as bar:
        for i in range(len(plans)):  # every file of the set, staged
            for st in (".png", ".csv", "_boundary.json"):
                outputs.path(f"{stems[i]}{st}")
        if workers == 1:
            for i, (task, user, x, y, fixed) in enumerate(plans):
                bar.set_postfix_str(f"{task_text(task)}/{user}", refresh=False)
                t0 = time.perf_counter()
                m = gain_map(task, user, x=x, y=y, method=args.method,
                             progress=bar.update, **fixed)
                write_gain_map_tables(m, outputs.staging, stems[i])
                maps[i] = (m, time.perf_counter() - t0)
        else:
            maps = _pool_maps(plans, stems, outputs.staging, workers, args.method, bar)
        bar.set_postfix_str("writing", refresh=True)
        if workers == 1:
            # one colour scale of t_100 for all the maps of a run
            t_range = shared_time_range([m for m, _ in maps.values()]) if len(maps) > 1 \
                else None
            for i in range(len(plans)):
                write_gain_map_png(maps[i][0], outputs.staging, stems[i], t_range=t_range)
        results = {}
        for i, (task, user, *_rest) in enumerate(plans):
            m, dt = maps[i]
            staged = gain_map_paths(m, outputs.staging, stems[i])
            paths = {k: outputs.final(os.path.basename(v)) for k, v in staged.items()}
            results[f"{_slug(task)}_{user}"] = (m, paths, dt)
    # committed: report
    warnings = {key: m.paper_point_warning() for key, (m, _, _) in results.items()}
    if args.json:
        for key, warning in warnings.items():
            if warning:  # stdout is the JSON: say it on stderr
                print(f"gain_map.py: warning: {_show(key)}: {warning}",
                      file=sys.stderr)

        def entry(m, paths, dt):
            d = dict(m.boundary_dict())
            d["files"] = paths
            d["seconds"] = round(dt, 3)
            return d

        if len(results) == 1:
            obj = entry(*next(iter(results.values())))
        else:
            obj = {"maps": {k: entry(*v) for k, v in results.items()}}
        print(dumps(obj))
        return 0
    for key, (m, paths, dt) in results.items():
        # "N not proved" (cells whose verdict is not proved) when N > 0
        say(f"{_show(key)}: {m.summary()}, {dt:.1f} s -> {', '.join(paths.values())}")
        if warnings[key]:
            say(f"  WARNING: {_show(key)}: {warnings[key]}")
        if m.box:
            rng = ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in m.box.items())
            say(f"  every operator in {rng}: "
                + ("certified" if m.certified else "NOT certified") + f"; {m.box_note}")
    return 0


class _Drawer:
    """A thread of this process that draws figures one after the other (for
    :func:`_pool_maps`: matplotlib is imported here); :meth:`draw` returns a
    :class:`concurrent.futures.Future` of the figure, :meth:`close` (also
    on an exception) lets no further figure start and joins the thread,
    before the staging folder goes.  The thread starts with the first
    figure, when the workers are forked already (no fork of a process
    with a thread that draws)."""

    def __init__(self):
        import queue

        self._jobs = queue.Queue()
        self._closed = False
        self._thread = None  # started by the first figure: after the forks

    def _run(self):
        while True:
            job = self._jobs.get()
            if job is None:
                return
            future, args, kwargs = job
            if self._closed or not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(write_gain_map_png(*args, **kwargs))
            except BaseException as exc:  # noqa: BLE001 - the future's result raises it
                future.set_exception(exc)

    def draw(self, *args, **kwargs):
        """``write_gain_map_png(*args, **kwargs)`` in the thread: a Future."""
        from concurrent.futures import Future

        if self._thread is None:
            import threading

            self._thread = threading.Thread(target=self._run, name="gain_map figures",
                                            daemon=True)
            self._thread.start()
        future = Future()
        self._jobs.put((future, args, kwargs))
        return future

    def close(self):
        self._closed = True
        if self._thread is not None:
            self._jobs.put(None)
            self._thread.join()


def _pool_maps(plans, stems, staging, workers, method, bar):
    """The maps and their files in ``staging``, on ``workers`` processes and
    this one; ``{i: (GainMap, seconds)}``.

    A worker computes a map and writes its CSV and boundary JSON into the
    staging folder.  The slowest map (the cone's human loop, logit k_d
    axis: ~1 s of boundary) starts first, in one task on a worker of its
    own forked at once, which hands the map's colour range
    (:func:`analysis.mapfiles.time_range_of` of its cells) on through a
    shared slot before the boundary.  This process then imports matplotlib
    and forks the other ``workers - 1`` workers, which have it without
    importing it again, for the other maps, each in two tasks: every map's
    cells and CSV first (their colour ranges), then the boundaries.  Once
    every colour range is in, the range the run's figures share is known,
    and each map's figure is drawn as soon as the map is done (the others
    while the slowest boundary is still computed), by an idle worker of
    the second pool or by a thread of this process (:class:`_Drawer`),
    whichever is free.  This process also draws the one bar (from a shared
    cell counter).
    """
    order = sorted(range(len(plans)),
                   key=lambda i: (plans[i][1] != "human", plans[i][0] != "rcm"))
    i0 = order[0]
    counter = shared_counter()
    slots = shared_slots(len(plans), 2)
    maps, cells, seconds, t_range, queued = {}, {}, {}, False, set()
    pending = {}  # future -> (where: "first", "pool" or "thread"; kind; map index)

    def kwargs(i):
        task, user, x, y, fixed = plans[i]
        return dict(directory=staging, stem=stems[i], x=x, y=y, method=method, **fixed)

    with worker_pool(1, counter=counter, slots=slots) as first:
        pending[first.submit(counted_call, map_with_tables, *plans[i0][:2],
                             on_cells=functools.partial(fill_slot, i0, time_range_of),
                             **kwargs(i0))] = ("first", "map", i0)
        import matplotlib.pyplot  # noqa: F401  (the second pool's workers have it)

        warm_up_figures()  # and the text's set-up

        drawer = _Drawer()
        try:
            # the boundary JSONs this process writes: in a thread of their
            # own (an fsync took up to 0.3 s here, with tasks to hand out)
            with worker_pool(workers - 1, counter=counter) as pool, \
                    ThreadPoolExecutor(1, thread_name_prefix="gain_map files") as files:
                for i in order[1:]:
                    box = any(isinstance(v, (tuple, list)) for v in plans[i][4].values())
                    pending[pool.submit(counted_call,
                                        map_with_tables if box else map_cells_with_csv,
                                        *plans[i][:2], **kwargs(i))] = (
                        "pool", "map" if box else "cells", i)
                while pending or len(queued) < len(plans):
                    done, _ = wait(pending, timeout=0.2 if t_range is not False else 0.01,
                                   return_when=FIRST_COMPLETED)
                    bar.update(counter.value - bar.n)
                    for f in done:
                        _, kind, i = pending.pop(f)
                        if kind == "cells":
                            cells[i], seconds[i] = f.result()
                            task, user, x, y, fixed = plans[i]
                            # the cells' quarter a boundary reads, not the map
                            pending[pool.submit(counted_call, map_boundary,
                                                boundary_view(cells[i]), x=x, y=y,
                                                method=method, **fixed)] = (
                                "pool", "boundary", i)
                        elif kind == "boundary":
                            bnd, dt = f.result()
                            m = with_boundary(cells[i], bnd)
                            pending[files.submit(write_gain_map_boundary_json, m, staging,
                                                 stems[i])] = ("files", "json", i)
                            maps[i] = (m, seconds[i] + dt)
                        elif kind == "map":
                            maps[i] = f.result()
                            cells.setdefault(i, maps[i][0])
                        else:  # a figure or a boundary JSON, written
                            f.result()
                    if t_range is False:
                        got = read_slots(slots)
                        if got[i0] is False or any(i not in cells for i in order[1:]):
                            continue
                        # the colour range shared by every map of the run
                        t_range = combine_time_ranges(
                            [got[i0]] + [time_range_of(cells[i]) for i in order[1:]])
                    for i in [i for i in order if i in maps and i not in queued]:
                        # to whichever is free: a worker of the pool, the thread
                        where = [w for w, _, _ in pending.values()]
                        if where.count("pool") < workers - 1:
                            f = pool.submit(write_gain_map_png, maps[i][0], staging,
                                            stems[i], t_range=t_range)
                            pending[f] = ("pool", "png", i)
                        elif "thread" not in where:
                            f = drawer.draw(maps[i][0], staging, stems[i], t_range=t_range)
                            pending[f] = ("thread", "png", i)
                        else:
                            break
                        queued.add(i)
                        if len(queued) == len(plans):
                            bar.set_postfix_str("writing", refresh=True)
        finally:
            drawer.close()
    return maps


def _operators(task, user, fixed):
    """Sampled operators of a box map (1 for a point map): the cells it costs."""
    from analysis.boxdesign import sampled_operators
    from analysis.robust import split_box

    kw, box = split_box({k: v for k, v in fixed.items() if k != "y_spacing"})
    return len(sampled_operators(dict(paper_design(task, user), **kw), box)) if box else 1


def _pickles(obj):
    import pickle

    try:
        pickle.dumps(obj)
    except Exception:  # noqa: BLE001 - any failure: not for worker processes
        return False
    return True


def _show(key):
    """``path/human``, ``fixture circle/human`` from a result key."""
    stem, user = key.rsplit("_", 1)
    return stem.replace("fixture_", "fixture ", 1) + "/" + user


def _slug(task):
    """``rcm``, ``path``, or ``fixture_NAME`` (file names)."""
    import re

    return task if isinstance(task, str) else \
        "fixture_" + re.sub(r"[^A-Za-z0-9_.-]+", "_", task.name)


def _axis_option(msg, task, user, x, y, args):
    """Prefix a library message with the command-line option it is about:
    ``--x``/``--y`` for an axis given, ``--n`` for a default axis' cell
    count, the default axis named otherwise."""
    msg = " ".join(str(msg).split())
    key = msg.split("=", 1)[0].strip()
    for ax, opt, given in ((x, "--x", args.x), (y, "--y", args.y)):
        if msg.startswith(opt[2:] + ":") or key == ax[0]:
            if msg.startswith(opt[2:] + ":"):
                msg = msg[len(opt) - 1:].strip()
            if given:
                return f"{opt} {ax[0]}: {msg}"
            if msg.startswith("n=") or " n=" in msg:
                return f"--n: {msg} (the default axes of {task_text(task)}/{user})"
            return (f"the default {opt[2:]} axis of {task_text(task)}/{user} ({ax[0]} "
                    f"{ax[1]:g} {ax[2]:g} {ax[3]}; choose another with {opt}): {msg}")
    return name_option(msg)


def _main_then_freeze(argv=None):
    """:func:`main`, then :func:`gc.freeze`: the process ends next, and the
    interpreter's final garbage collection over everything the run made
    (maps, matplotlib, scipy: 0.14 of the 0.2 s the exit took) is not
    needed for any file (all written, closed and committed) or output
    (flushed at exit as before); atexit handlers still run."""
    code = main(argv)
    import gc

    gc.freeze()
    return code


if __name__ == "__main__":
    exit_main(_main_then_freeze, "gain_map.py")
