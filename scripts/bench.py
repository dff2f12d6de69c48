"""Performance benchmark: batched analysis against per-point python-control.

Everything is measured side by side in this process, on the same inputs:

gain map
    A ``--map-n`` x ``--map-n`` (default 200 x 200) map of the path task,
    perfect user, servo delay 2 ticks and sensor latency 3 ticks (sensor
    read every tick; 6 states), force x k_d, through
    :func:`analysis.gainmap.gain_map` (``method="auto"``, no boundary),
    against the per-cell python-control way: ``symbolic.closed_loop(...)``
    (a ``control.StateSpace``) and ``.poles()`` one cell at a time, on a
    random subsample of ``--baseline-cells`` cells (default 500) of the same
    grid; the two spectral radii are compared on that subsample.  Also
    reported, as the bound of the eigenvalue route: batched
    ``numpy.linalg.eigvals`` of the same stacked matrices alone
    (``eigvals_matrices_per_s``) and the map with ``method="eigvals"``.
k_d intervals
    :func:`analysis.stability.stable_kd_intervals_batch` at ``--kd-points``
    forces (same timing) against bisection on per-point python-control poles
    to the same 1e-9 tolerance (``analysis.stability._kd_bisection_baseline``)
    on the first ``--kd-baseline-points`` (default 30) of them.
simulation
    :func:`bench.simulation.benchmark_simulation`.
memory
    Peak traced memory (:mod:`tracemalloc`) of a ``--memory-n`` squared
    (default 1000 x 1000) map of the same task, boundary included.
start-up
    :mod:`bench.startup`, each a fresh process, best of
    ``--startup-repeat`` (default 3): ``main_job_s``, the README's main job
    ``gain_map.py --out DIR`` (``--n`` from ``--main-job-n``, default 200)
    with a warm derivation cache (after one untimed run), and
    ``main_job_uncached_s`` with an empty one (``--uncached-repeat`` runs,
    default 1; 0: null); ``cli_cold_s``, program name -> seconds of
    ``stable_kd.py`` and ``margins.py`` (path, human, ``--json``) and
    ``check_margins.py designs/paper.toml`` (``--gate-file``) with a warm cache,
    ``cli_uncached_s`` with an empty one (the shipped derivations of the
    paper's models), ``cli_derived_s`` with an empty one and
    ``VFSTAB_SHIPPED=0`` (the sympy derivation); ``cli_*_cpu_s`` the CPU
    times of the same runs.
validation
    ``validate_s`` and ``validate_cpu_s``: ``scripts/validate.py`` at its
    defaults in a fresh process (wall, best of ``--validate-repeat``,
    default 1, 0: null; and that run's CPU time), with the load before and
    after (``validate_load_average``).

robust k_d set (:mod:`bench.bench_robust`)
    ``robust_kd_s``: the k_d set stable for every operator of a three-axis
    arm box on the 47-state path/human loop (tick rate, Edge Theorem),
    beside ``robust_kd_dense_s``, the intersection of the exact point sets
    of a ``--robust-dense-n`` cubed grid of the box (default 5: 125
    operators), their ratio and the difference of the two upper ends;
    ``robust_kd_lifted_*`` the same box on the paper's lifted loop (branch
    and bound, certified) beside the dense grid and its extrapolated time at
    equal accuracy.

paper maps, Monte Carlo, gate (:mod:`bench.bench_maps`)
    ``maps``: one object per README main-job map (rcm/path x perfect/human,
    ``--maps-n`` squared) with ``cells_per_s``, ``speedup_vs_control``,
    ``speedup_vs_eigvals`` (wall time; ``cpu_speedup_vs_control`` and
    ``cpu_speedup_vs_eigvals`` the same on CPU time), ``limit_cells_per_s`` and the agreement with the
    eigenvalue route (the cone's maps on the job's logit ``k_d`` axis), and
    ``floor``: the map's stage breakdown in the same run (CPU ms and cells
    per stage, counted numpy work), ``numpy_floor_cells_per_s`` (the
    required stages' counted work at numpy's per-element and per-call costs
    measured in the run) and ``bound``, the stage that bounds it, with the
    rates issue 12's ratios need (``needed_cells_per_s_vs_control``: 1000x
    per-cell python-control, ``needed_cells_per_s_vs_eigvals``: 100x batched
    eigvals) and, in ``bound``, each one the numpy floor itself cannot reach;
    ``monte_carlo_samples_per_s``; ``gate_paper_s`` (``--gate-file``, default
    ``designs/paper.toml``); ``human_map_peak_memory_mb``
    (traced) and ``human_map_peak_rss_mb`` (resident) of a ``--human-memory-n``
    squared path/human map (default 2000) in a fresh process.  The paper maps
    run first, each map with its two baselines in interleaved rounds
    (``maps_timing`` says how); first on glibc's default heap thresholds (what
    a library user calling ``gain_map`` gets: each map's ``library_default``,
    with ``minor_faults_per_map``), then with the programs' setting
    (:func:`analysis.heap.keep_freed_heap`, what ``scripts/gain_map.py`` and
    every program runs with; ``heap`` records it), under which ``maps[i]``
    and every later figure are measured.  ``main_job_cpu_s``
    beside ``main_job_s``: the job's CPU seconds, workers included.  ``uptime``
    (and ``uptime_start``) record the machine's load beside the numbers.

``--json`` prints one JSON object; every timing (batched and baseline) is
the best of ``--repeat`` runs (default 3; the simulation's of
``--sim-repeat``, default 7, its batch being five times longer than its
baseline; the four paper maps' and their baselines' of ``--maps-repeat``,
default 9, a map taking only 5-40 ms), which damps the noise of a shared machine the same way on both
sides.  The ``*_cpu_*`` figures are the
same ratios from the best process CPU times (``time.process_time``), which
other processes on a shared machine disturb less than wall time.  Both sides run with one BLAS
thread: ``OPENBLAS_NUM_THREADS`` and ``OMP_NUM_THREADS`` default to 1 (set
before numpy is imported; a value in the environment wins), reported as
``blas_threads``.
"""

from __future__ import annotations

if __name__ == "__main__":
    import _interrupt  # noqa: F401  (Ctrl-C while importing: one line, exit 130)

import math
import os
import platform
import sys
import time
import tracemalloc
import warnings

# One BLAS/OpenMP thread for both sides alike, set before numpy is imported
# (a value set by the user wins): on a shared 2-core machine a second thread
# only adds contention for the small matrices measured here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import (  # noqa: E402
    Parser, add_progress_option, dumps, progress_bar, progress_wanted, exit_main,
    say)
from analysis.heap import heap_setting  # noqa: E402
from bench.bench_maps import (  # noqa: E402
    TIMING as MAPS_TIMING,
    bench_gate,
    bench_human_memory,
    bench_maps,
    bench_monte_carlo,
)
from analysis.gainmap import MAX_CELLS, gain_map  # noqa: E402
from analysis.stability import _kd_bisection_baseline, stable_kd_intervals_batch  # noqa: E402
from models.params import SERVO_PERIOD, paper_design  # noqa: E402
from bench.simulation import benchmark_simulation  # noqa: E402
from bench.bench_robust import bench_robust  # noqa: E402
from symbolic import closed_loop, plant_arrays  # noqa: E402

TASK, USER = "path", "perfect"
TIMING = dict(servo_delay=2 * SERVO_PERIOD, sensor_period=SERVO_PERIOD,
              sensor_latency=3 * SERVO_PERIOD)
FORCE = (0.5, 4.0)
KD = (0.0, 0.6)

#: Longest --sim-duration (s): ten times the default 12 s.  The simulation
#: benchmark runs a batch of --sim-batch members (1000) and --sim-baseline
#: scalar runs for that long, --sim-repeat (7) times: at 120 s that is
#: 36 000 ticks a member, minutes of CPU; inf or 1e300 was a crash.
MAX_SIM_DURATION = 120.0


def _blas_threads():
    """BLAS threads in effect: threadpoolctl's report if installed, else the
    ``OPENBLAS_NUM_THREADS`` value this script set (or the user's)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return int(os.environ["OPENBLAS_NUM_THREADS"])
    counts = [d["num_threads"] for d in threadpool_info() if d.get("user_api") == "blas"]
    return int(max(counts)) if counts else int(os.environ["OPENBLAS_NUM_THREADS"])


def _uptime():
    """``uptime``'s line (load averages beside the numbers), or the load averages."""
    import subprocess

    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5,
                              check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average: " + ", ".join(f"{v:.2f}" for v in os.getloadavg())


def _best(fn, repeat, cpu=None):
    """Best wall time of ``repeat`` calls (and, into ``cpu`` if given, a
    list, the best process CPU time: less sensitive to other processes on a
    shared machine), and the last result."""
    best, best_cpu, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    if cpu is not None:
        cpu.append(best_cpu)
    return best, out


def bench_gain_map(n, n_baseline, repeat, seed=0):
    x, y = ("force", *FORCE, n), ("k_d", *KD, n)
    gain_map(TASK, USER, x=("force", *FORCE, 4), y=("k_d", *KD, 4), boundary=False,
             **TIMING)  # warm caches (sympy derivation, lambdify)
    cpu = []
    t_map, m = _best(lambda: gain_map(TASK, USER, x=x, y=y, boundary=False, **TIMING),
                     repeat, cpu)
    t_eigmap, m_eig = _best(lambda: gain_map(TASK, USER, x=x, y=y, boundary=False,
                                             method="eigvals", **TIMING), repeat)
    p = paper_design(TASK, USER)
    p.update(TIMING)
    p.pop("force")
    p.pop("k_d")
    F, K = np.meshgrid(m.x, m.y)
    A = plant_arrays(TASK, USER, force=F, k_d=K, **p).A
    A = A.reshape(-1, *A.shape[-2:])
    t_eig, _ = _best(lambda: np.linalg.eigvals(A), repeat)
    rng = np.random.default_rng(seed)
    cells = rng.choice(m.stable.size, size=min(n_baseline, m.stable.size), replace=False)
    closed_loop(TASK, USER, force=2.0, k_d=0.1, **p).poles()  # warm (imports control)
    t_base, rho_b = _best(lambda: np.array([
        np.abs(closed_loop(TASK, USER, force=float(F.flat[i]), k_d=float(K.flat[i]),
                           **p).poles()).max() for i in cells]), repeat, cpu)
    cells_per_s = m.stable.size / t_map
    base_per_s = cells.size / t_base
    cpu_cells, cpu_base = m.stable.size / cpu[0], cells.size / cpu[1]
    return {
        "gain_map_cells_per_s": cells_per_s,
        "baseline_cells_per_s": base_per_s,
        "gain_map_speedup": cells_per_s / base_per_s,
        "gain_map_cpu_cells_per_s": cpu_cells,
        "baseline_cpu_cells_per_s": cpu_base,
        "gain_map_cpu_speedup": cpu_cells / cpu_base,
        "gain_map_eigvals_cells_per_s": m.stable.size / t_eigmap,
        "eigvals_matrices_per_s": A.shape[0] / t_eig,
        "gain_map_vs_baseline_max_abs_diff": float(
            np.abs(m.spectral_radius.flat[cells] - rho_b).max()),
        "gain_map_vs_eigvals_max_abs_diff": float(
            np.abs(m.spectral_radius - m_eig.spectral_radius).max()),
        "gain_map_cells": int(m.stable.size),
        "baseline_cells": int(cells.size),
        "gain_map_states": int(A.shape[-1]),
        "gain_map_method": m.method,
    }


def bench_kd(n_points, n_baseline, repeat):
    forces = np.linspace(*FORCE, n_points)
    stable_kd_intervals_batch(TASK, USER, force=forces[:2], **TIMING)  # warm
    cpu = []
    t_b, res = _best(lambda: stable_kd_intervals_batch(TASK, USER, force=forces,
                                                       **TIMING), repeat, cpu)
    nb = min(n_baseline, n_points)
    _kd_bisection_baseline(TASK, USER, force=forces[:1], **TIMING)  # warm
    t_base, ref = _best(lambda: _kd_bisection_baseline(TASK, USER, force=forces[:nb],
                                                        **TIMING), repeat, cpu)
    # the baseline finds the upper end of the piece containing k_d = 1e-3
    ours = np.array([next((hi for lo, hi in p if lo < 1e-3 < hi), np.nan)
                     for p in res.intervals.ravel()[:nb]])
    pts = n_points / t_b
    base = nb / t_base
    return {
        "kd_interval_points_per_s": pts,
        "kd_interval_baseline_points_per_s": base,
        "kd_interval_speedup": pts / base,
        "kd_interval_cpu_speedup": (n_points / cpu[0]) / (nb / cpu[1]),
        "kd_interval_vs_baseline_max_abs_diff": float(np.nanmax(np.abs(ours - ref))),
        "kd_interval_points": int(n_points),
        "kd_interval_baseline_points": int(nb),
        "kd_interval_fallbacks": int(res.n_fallback),
    }


def bench_memory(n):
    x, y = ("force", *FORCE, n), ("k_d", *KD, n)
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        m = gain_map(TASK, USER, x=x, y=y, **TIMING)
        dt = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return {"peak_memory_mb": peak / 2**20, "memory_map_cells": int(m.stable.size),
            "memory_map_seconds": dt}


def bench_validate(repeat):
    """``scripts/validate.py`` in a fresh process (:func:`bench.startup.
    validate_time`); ``None`` figures when ``repeat`` is 0."""
    if not repeat:
        return {"validate_s": None, "validate_cpu_s": None,
                "validate_load_average": None}
    from bench.startup import validate_time

    return validate_time(repeat)


def bench_startup(main_job_n, repeat, uncached_repeat, gate_file=None):
    """Fresh-process timings (:mod:`bench.startup`): the README's main job
    and the command-line programs, warm and with an empty derivation cache
    (``gate_file``: the designs file of ``check_margins.py``, default
    ``designs/paper.toml``)."""
    from bench.startup import CLI_PROGRAMS, startup_times

    programs = dict(CLI_PROGRAMS)
    if gate_file is not None:
        programs["check_margins.py"] = [os.path.abspath(gate_file)]
    return startup_times(main_job_n=main_job_n, repeat=repeat,
                         uncached_repeat=uncached_repeat, programs=programs)


def main(argv=None):
    p = Parser(prog="bench.py", description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--map-n", type=int, default=200, help="gain-map side (default 200)")
    p.add_argument("--baseline-cells", type=int, default=500,
                   help="cells of the per-cell python-control baseline (default 500)")
    p.add_argument("--kd-points", type=int, default=2000,
                   help="parameter points of the batched k_d sets (default 2000)")
    p.add_argument("--kd-baseline-points", type=int, default=30,
                   help="points of the bisection baseline (default 30)")
    p.add_argument("--sim-batch", type=int, default=1000, help="simulation batch")
    p.add_argument("--sim-baseline", type=int, default=4, help="scalar simulation runs")
    p.add_argument("--sim-duration", type=float, default=12.0,
                   help=f"simulated s per run, in (0, {MAX_SIM_DURATION:g}] (default 12)")
    p.add_argument("--memory-n", type=int, default=1000,
                   help="side of the memory map (default 1000)")
    p.add_argument("--maps-n", type=int, default=200,
                   help="side of the four paper maps (default 200, as the README job)")
    p.add_argument("--control-cells", type=int, default=100,
                   help="cells of the per-cell python-control baseline of the paper "
                        "maps (default 100)")
    p.add_argument("--eig-cells", type=int, default=1500,
                   help="random cells of the batched-eigvals comparison of the paper "
                        "maps (default 1500, plus up to 500 next to |rho| = 1)")
    p.add_argument("--mc-samples", type=int, default=100_000,
                   help="Monte Carlo samples (path, human; default 100000; the "
                        "radius and eigenvalue checks take at most 2000)")
    p.add_argument("--human-memory-n", type=int, default=2000,
                   help="side of a path/human map whose peak memory is measured in a "
                        "fresh process (default 2000, issue 12's; 0 skips it)")
    p.add_argument("--robust-dense-n", type=int, default=5,
                   help="grid side of the dense-sampling baseline of the robust k_d "
                        "set (default 5: 125 operators)")
    p.add_argument("--repeat", type=int, default=3, help="best of N (default 3)")
    p.add_argument("--maps-repeat", type=int, default=9,
                   help="rounds for the four paper maps and their baselines, best "
                        "of N per side (default 9: a map takes 5-40 ms, and on a "
                        "shared machine a best of 3 read up to 1.5x the best of 12; "
                        "the map and python-control alternate round by round; "
                        "the floor's numpy costs are each the best of as many "
                        "runs, at most 7)")
    p.add_argument("--sim-repeat", type=int, default=7,
                   help="best of N for the simulation (default 7: its batch runs "
                        "five times longer than its baseline, and on a shared "
                        "machine needs more tries to see an undisturbed run)")
    p.add_argument("--main-job-n", type=int, default=200,
                   help="map side of the timed main job, gain_map.py --n (default 200, "
                        "the README's)")
    p.add_argument("--startup-repeat", type=int, default=3,
                   help="best of N for the fresh-process timings (default 3)")
    p.add_argument("--uncached-repeat", type=int, default=1,
                   help="runs with an empty derivation cache per start-up figure "
                        "(default 1; 0 leaves them out)")
    p.add_argument("--validate-repeat", type=int, default=1,
                   help="runs of scripts/validate.py (default 1; 0 leaves it out)")
    p.add_argument("--gate-file", default=None,
                   help="designs file of the gate's timings, gate_paper_s (in this "
                        "process) and cli_cold_s's check_margins.py (default "
                        "designs/paper.toml, issue 12's; a smaller file for a quick "
                        "run: the keys stay, the figures are that file's)")
    add_progress_option(p)
    args = p.parse_args(argv)
    for opt in ("map_n", "baseline_cells", "kd_points", "kd_baseline_points",
                "sim_batch", "sim_baseline", "memory_n", "repeat", "maps_repeat",
                "sim_repeat",
                "main_job_n", "startup_repeat",
                "maps_n", "control_cells", "eig_cells", "mc_samples", "human_memory_n",
                "robust_dense_n"):
        lo = 2 if opt in ("map_n", "memory_n", "main_job_n", "maps_n",
                          "robust_dense_n") else \
            0 if opt == "human_memory_n" else 1
        if getattr(args, opt) < lo:
            p.error(f"--{opt.replace('_', '-')}={getattr(args, opt)} is outside [{lo}, inf)")
    for opt in ("uncached_repeat", "validate_repeat"):
        if getattr(args, opt) < 0:
            p.error(f"--{opt.replace('_', '-')}={getattr(args, opt)} is outside [0, inf)")
    if args.gate_file is not None:
        if not os.path.isfile(args.gate_file):
            p.error(f"--gate-file: gate_file={args.gate_file!r} is not a file")
        from analysis.gate import load_designs

        try:  # read now: a bad file would end the run after minutes of maps
            load_designs(args.gate_file)
        except (OSError, ValueError) as exc:  # DesignFileError: the file's own reason
            p.error(f"--gate-file: gate_file={args.gate_file!r}: {exc}")
    if not 0 < args.sim_duration <= MAX_SIM_DURATION:  # also refuses nan and inf
        p.error(f"--sim-duration: sim_duration={args.sim_duration:g} is outside "
                f"(0, {MAX_SIM_DURATION:g}] s (ten times the default: the batch "
                f"simulates --sim-batch members for that long, --sim-repeat times)")
    side_max = math.isqrt(MAX_CELLS)  # a square map of at most MAX_CELLS cells
    for opt in ("map_n", "memory_n", "main_job_n", "maps_n", "human_memory_n"):
        if getattr(args, opt) > side_max:
            p.error(f"--{opt.replace('_', '-')}: {opt}={getattr(args, opt)} is outside "
                    f"[2, {side_max}] (a square map of at most analysis.gainmap."
                    f"MAX_CELLS = {MAX_CELLS} cells)")
    out = {"uptime_start": _uptime()}
    with warnings.catch_warnings(), progress_bar(progress_wanted(args), total=9,
                                                 desc="bench", unit="benchmark") as bar:
        warnings.simplefilter("ignore", UserWarning)
        # first, on a process that has run nothing else yet: the paper maps
        # on glibc's default heap thresholds (a library user's), then the
        # programs' setting (analysis.heap) for them and everything after
        bar.set_postfix_str("paper maps")
        out["maps"] = bench_maps(args.maps_n, args.maps_repeat, args.control_cells,
                                 args.eig_cells)
        out["maps_timing"] = MAPS_TIMING
        bar.update(1)
        bar.set_postfix_str("gain map")
        out.update(bench_gain_map(args.map_n, args.baseline_cells, args.repeat))
        bar.update(1)
        bar.set_postfix_str("k_d sets")
        out.update(bench_kd(args.kd_points, args.kd_baseline_points, args.repeat))
        bar.update(1)
        bar.set_postfix_str("simulation")
        out.update(benchmark_simulation(n_batch=args.sim_batch,
                                        n_baseline=args.sim_baseline,
                                        duration=args.sim_duration,
                                        repeat=args.sim_repeat))
        bar.update(1)
        bar.set_postfix_str("memory")
        out.update(bench_memory(args.memory_n))
        bar.update(1)
        bar.set_postfix_str("start-up")
        out.update(bench_startup(args.main_job_n, args.startup_repeat,
                                 args.uncached_repeat, args.gate_file))
        bar.set_postfix_str("validation")
        out.update(bench_validate(args.validate_repeat))
        bar.update(1)
        bar.set_postfix_str("monte carlo")
        out.update(bench_monte_carlo(args.mc_samples,
                                     radius_n=min(2000, args.mc_samples),
                                     check_n=min(2000, args.mc_samples)))
        bar.update(1)
        bar.set_postfix_str("gate")
        out.update(bench_gate(args.repeat, args.gate_file))
        bar.update(1)
        bar.set_postfix_str("robust k_d")
        out.update(bench_robust(args.repeat, args.robust_dense_n))
        bar.update(1)
        if args.human_memory_n:
            out.update(bench_human_memory(args.human_memory_n))
    out["uptime"] = _uptime()
    out["blas_threads"] = _blas_threads()
    out["heap"] = heap_setting()
    out["machine"] = {"cpu_count": os.cpu_count(), "python": platform.python_version(),
                      "numpy": np.__version__,
                      "load_average_1min": round(os.getloadavg()[0], 2)}
    if args.json:
        print(dumps(out))
    else:
        for k, v in out.items():
            say(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    # the programs' heap setting (analysis.heap) is made by bench_maps, after
    # the paper maps on glibc's defaults
    exit_main(main, "bench.py", keep_heap=False)
