"""Benchmarks of the four paper gain maps, the Monte Carlo and the margin gate.

Driven by ``scripts/bench.py`` (keys ``maps``, ``monte_carlo_samples_per_s``,
``gate_paper_s``, ``human_map_peak_memory_mb``); every ratio is measured side
by side in one process, on the same cells, with one BLAS thread.

maps
    The README main job's maps (``scripts/gain_map.py`` with no options:
    rcm/path x perfect/human, force x k_d, ``n`` x ``n``, paper defaults)
    through :func:`analysis.gainmap.gain_map` (``method="auto"``, no
    boundary), in ``repeat`` rounds interleaved with its baselines below
    (scripts/bench.py's ``--maps-repeat``, default 9: a 200 x 200 map takes
    5-40 ms, and a min of 3 read up to 1.5x the min of 12 on this shared
    machine), each side's best round (:data:`TIMING`, the JSON's
    ``maps_timing``), with the programs' heap setting
    (:mod:`analysis.heap`); ``library_default`` the same on glibc's
    defaults, measured first (:func:`bench_maps`), and
    ``minor_faults_per_map`` in both.  Against, on random subsamples of the same
    cells: per-cell python-control (``symbolic.closed_loop(...).poles()``, a
    ``control.StateSpace`` per cell) and batched ``numpy.linalg.eigvals`` of
    the stacked closed-loop matrices of :func:`symbolic.plant_arrays` (the
    ``method="eigvals"`` route, matrices included; ``eigvals_only`` the
    eigenvalues of prebuilt stacks alone).  The subsample compared with the
    eigenvalue route holds random cells and every cell with ``|rho - 1| <
    0.02`` (up to 500): stable/unstable and the spectral radius are compared
    there.

    ``cpu_cells_per_s`` (``map_cpu_s``) is the same rate on the process's
    CPU time, the figure that stays meaningful on a loaded machine (the wall
    time then includes waiting for a core); ``cpu_speedup_vs_control`` and
    ``cpu_speedup_vs_eigvals`` the two ratios on CPU time, each side's best
    of ``repeat``.

    ``limit_cells_per_s`` is the flop-count limit of issue 12's model: a
    stability decision by a Schur-Cohn/Jury recursion of ``n^2`` flops plus
    three Newton steps of ``8 n`` flops each on the degree-``n``
    characteristic polynomial, at the machine's measured single-thread
    ``dgemm`` rate (``machine_flops_per_s``, the best rate numpy reaches
    here); a bound that ignores memory traffic and numpy's per-call cost.

    ``floor`` (:func:`map_floor`): what bounds the map's rate, measured in
    the same run; with the rates issue 12's ratios need
    (``needed_cells_per_s_vs_control``: 1000 times per-cell python-control,
    ``needed_cells_per_s_vs_eigvals``: 100 times batched eigvals), whether
    the map reaches them (``reached_vs_*``) and whether the numpy floor
    does (``floor_reaches_vs_*``; when it does not, ``bound`` says so with
    the numbers: no work on these kernels in numpy reaches that ratio).  The map once more with the kernels' stage timers and work
    counters on (:mod:`analysis.polyprofile`, best of ``repeat`` on CPU
    time): per stage its exclusive CPU and wall milliseconds, the cells
    (rows) it handled, the numpy calls and element operations its kernels
    count; the required stages (every stage but the route selection and the
    cluster stage's bookkeeping, :data:`SKIPPABLE`) priced at numpy's
    per-element and per-call costs measured in this run
    (:func:`numpy_costs`); ``numpy_floor_cells_per_s`` the cells over that
    time, ``bound`` the stage with the largest share.  The counts are lower
    bounds of the kernels' element work (index gathers and boolean
    bookkeeping are not counted; the costs are in-cache rates), so the floor
    is an upper bound of the rate these kernels can reach in numpy.
monte_carlo_samples_per_s
    :func:`analysis.sweep.monte_carlo_human` on ``path`` (serial executor),
    the certified decision; ``monte_carlo_radius_samples_per_s`` with the
    spectral radius, ``monte_carlo_check`` the decision against eigenvalues.
gate_paper_s
    :func:`analysis.gate.check_designs` on ``designs/paper.toml`` in this
    process (derivations warm: the cold start is ``cli_cold_s``'s).
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import time

import numpy as np

_ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir)

__all__ = ["bench_maps", "bench_monte_carlo", "bench_gate", "bench_human_memory",
           "paper_map_axes", "paper_map_spacing", "machine_flops_per_s", "map_floor",
           "numpy_costs", "SKIPPABLE"]

#: Stages a map could do without (their work is bookkeeping, not a
#: certificate or its inputs): left out of the floor, with the reason.
SKIPPABLE = {
    "column stats": "route selection from the coefficients' ranges (the closed form's "
                    "structure is known before the cells are)",
    "cluster stage": "the cluster stage's bookkeeping (neighbour gathers, passes)",
}


def _gain_map_script():
    spec = importlib.util.spec_from_file_location(
        "_vfstab_gain_map_script", os.path.join(_ROOT, "scripts", "gain_map.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def paper_map_axes(task, user, n):
    """Axes of the README main job's map (``scripts/gain_map.py`` defaults)."""
    x, y = _gain_map_script().default_axes(task, user)
    return x[:3] + (n,), y[:3] + (n,)


def paper_map_spacing(task, user):
    """``y_spacing`` of the README main job's map: ``"logit"`` for the cone's
    k_d axis (``scripts/gain_map.py``'s ``default_spacing``), else ``"linear"``."""
    mod = _gain_map_script()
    return mod.default_spacing(task, mod.default_axes(task, user)[1])


def _ratio(base_s, s):
    """``base_s / s`` (seconds per cell of the baseline over the map's), inf
    where the map's CPU time read 0."""
    return base_s / s if s > 0 else float("inf")


def _best(fn, repeat, cpu=None):
    """Best wall time of ``repeat`` calls and the last result; ``cpu``, a
    list, gets the best CPU time (:func:`time.process_time`) of the calls."""
    best, best_cpu, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    if cpu is not None:
        cpu.append(best_cpu)
    return best, out


def machine_flops_per_s(n=256, repeat=5):
    """Best single-process ``dgemm`` rate (flop/s) on ``n`` x ``n`` matrices."""
    rng = np.random.default_rng(0)
    a, b = rng.random((n, n)), rng.random((n, n))
    t, _ = _best(lambda: a @ b, repeat)
    return 2.0 * n**3 / t


def _limit_flops_per_cell(n):
    return n * n + 3 * 8 * n


def _cpu_per_call(fn, loops=200, repeat=7):
    """Best CPU seconds per call of ``fn`` (``loops`` calls, best of ``repeat``)."""
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        for _ in range(loops):
            fn()
        best = min(best, time.process_time() - c0)
    return best / loops


#: Best of how many runs a :func:`numpy_costs` figure is (at most).
COST_REPEAT = 7


def _cost_repeat(repeat):
    """The runs of a :func:`numpy_costs` figure for a measurement of
    ``repeat`` rounds: as many, at most :data:`COST_REPEAT` (a smoke run of
    one round measures each cost once)."""
    return min(COST_REPEAT, max(1, int(repeat)))


def numpy_costs(n=8192, repeat=COST_REPEAT):
    """numpy's costs on this machine, measured now (CPU time, in cache).

    ``call_s``: the least CPU time of a numpy call on one element (multiply,
    add, abs); per-element seconds of each work kind of
    :mod:`analysis.polyprofile` from arrays of ``n`` elements (less the
    call): ``c`` complex multiply, ``r`` real multiply, ``f`` the cheapest
    of complex ``abs``, ``log`` and ``sqrt``, ``a`` the cheaper of complex
    ``angle`` and ``exp``, ``fft`` a complex FFT of length 128 per element
    and ``log2`` of the length.  Each the best of several runs: lower bounds
    of what the kernels pay (larger arrays leave the cache): the best of
    ``repeat`` runs.
    """
    rng = np.random.default_rng(0)
    x1 = rng.random(1) + 0.5
    z1 = x1 + 1j * x1
    call = min(_cpu_per_call(lambda: x1 * x1, repeat=repeat),
               _cpu_per_call(lambda: x1 + x1, repeat=repeat),
               _cpu_per_call(lambda: np.abs(z1), repeat=repeat))
    loops = max(4, 40 * 8192 // n)  # about the same CPU time for every n
    x = rng.random(n) + 0.5
    y = rng.random(n) + 0.5
    z = x + 1j * y
    w = y + 1j * x

    def per(fn):
        return max(_cpu_per_call(fn, loops=loops, repeat=repeat) - call, 0.0) / n

    f = min(per(lambda: np.abs(z)), per(lambda: np.log(x)), per(lambda: np.sqrt(x)))
    a = min(per(lambda: np.angle(z)), per(lambda: np.exp(z)))
    K = 128
    zz = z.reshape(-1, K)
    fft = max(_cpu_per_call(lambda: np.fft.fft(zz, axis=1), loops=max(2, loops // 2),
                            repeat=repeat)
              - call, 0.0) / (
        n * math.log2(K))
    return {"call_s": call, "c": per(lambda: z * w), "r": per(lambda: x * y), "f": f,
            "a": a, "fft": fft, "s": 1.0}


def _min_costs(a, b):
    """The smaller of two :func:`numpy_costs` measurements, kind by kind."""
    return {k: min(a[k], b[k]) for k in a}


def _priced(st, costs):
    return (sum(st["work"][k] * costs[k] for k in st["work"])
            + st["calls"] * costs["call_s"])


def map_floor(task, user, x, y, y_spacing, map_cpu_s, repeat=3, costs=None):
    """The ``floor`` object of :func:`bench_map` (module docstring).

    ``map_cpu_s`` the map's best CPU time with the profile off (the rate the
    floor is compared with); ``costs`` a pair of :func:`numpy_costs` (in
    cache, 8192 elements; and 65536 elements, the size of the kernels'
    working arrays, out of the first-level cache: ``numpy_floor_ms_65536``),
    measured now when None; measured again after the profiled runs, the
    smaller of the two kept (a shared machine's load raises them); each
    cost the best of ``repeat`` runs, at most :data:`COST_REPEAT`.  A
    stage's ``floor_ms`` is the smaller of its priced work (``priced_ms``)
    and its measured CPU time (priced above measured: the costs were taken
    under more load than the stage ran; ``priced_above_measured`` names
    such stages).
    """
    from analysis import polyprofile
    from analysis.gainmap import gain_map

    cr = _cost_repeat(repeat)
    costs, costs_big = (numpy_costs(repeat=cr), numpy_costs(65536, repeat=cr)) \
        if costs is None else costs
    best = None
    for _ in range(max(1, repeat)):
        with polyprofile.profiled() as rec:
            c0, t0 = time.process_time(), time.perf_counter()
            m = gain_map(task, user, x=x, y=y, boundary=False, y_spacing=y_spacing)
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        if best is None or cpu < best[0]:
            best = (cpu, wall, rec)
    cpu, wall, rec = best
    costs, costs_big = _min_costs(costs, numpy_costs(repeat=cr)), _min_costs(
        costs_big, numpy_costs(65536, repeat=cr))
    size = int(m.stable.size)
    stages = {}
    floor_s = floor_big = 0.0
    above = []
    for name, st in sorted(rec.stages.items(), key=lambda kv: -kv[1]["cpu_s"]):
        required = name not in SKIPPABLE
        counted = any(v for v in st["work"].values())
        work_s = _priced(st, costs) if counted else st["cpu_s"]
        priced = min(work_s, st["cpu_s"])
        if work_s > st["cpu_s"] and required:
            above.append(name)
        floor_big += (min(_priced(st, costs_big), st["cpu_s"]) if counted else st["cpu_s"]
                      ) if required else 0.0
        stages[name] = {
            "cpu_ms": 1e3 * st["cpu_s"], "wall_ms": 1e3 * st["wall_s"],
            "cells": int(st["cells"]), "entries": int(st["entries"]),
            "numpy_calls": int(st["calls"]),
            "work": {k: v for k, v in st["work"].items() if v},
            "required": required,
            "floor_ms": 1e3 * priced if required else 0.0,
            "priced_ms": 1e3 * work_s,
            "priced": ("counted work at numpy's costs" if counted
                       else "measured (no elementwise work counted)"),
        }
        if not required:
            stages[name]["skippable_because"] = SKIPPABLE[name]
        floor_s += priced if required else 0.0
    req = {k: v for k, v in stages.items() if v["required"]}
    top = max(req, key=lambda k: req[k]["floor_ms"]) if req else None
    where = "" if top is None else (
        f"on {req[top]['cells']} cells ({100.0 * req[top]['cells'] / size:.0f} % of {size})"
        if top != "table" else f"on {req[top]['cells']} nodes (per family, not per cell)")
    rate = size / floor_s if floor_s > 0 else float("inf")
    stage_sum = sum(v["cpu_ms"] for v in stages.values())
    bound = "no stage recorded (no polynomial route)" if top is None else (
        f"{task}/{user}: '{top}' {where}: "
        f"{req[top]['floor_ms']:.1f} of the {1e3 * floor_s:.1f} ms numpy floor "
        f"({req[top]['cpu_ms']:.1f} ms measured; map {1e3 * map_cpu_s:.1f} ms CPU)")
    return {
        "stages": stages,
        "stages_cpu_ms": stage_sum,
        "map_cpu_ms": 1e3 * cpu, "map_wall_ms": 1e3 * wall,
        "unprofiled_map_cpu_ms": 1e3 * map_cpu_s,
        "numpy_costs": {("call_us" if k == "call_s" else k + "_ns"):
                        (1e6 * v if k == "call_s" else 1e9 * v)
                        for k, v in costs.items() if k != "s"},
        "numpy_costs_65536": {("call_us" if k == "call_s" else k + "_ns"):
                              (1e6 * v if k == "call_s" else 1e9 * v)
                              for k, v in costs_big.items() if k != "s"},
        "numpy_floor_ms": 1e3 * floor_s,
        "numpy_floor_ms_65536": 1e3 * floor_big,
        "numpy_floor_cells_per_s": rate,
        "bound": bound,
        "priced_above_measured": above,
    }


#: Issue 12's ratio targets: to per-cell python-control and to batched eigvals.
TARGET_VS_CONTROL = 1000.0
TARGET_VS_EIGVALS = 100.0


def _targets(floor, rate, eig_rate, ctrl_rate, size=None):
    """The rates issue 12's ratios ask for, beside the map's and its numpy
    floor, added to ``floor`` (and a clause to its ``bound`` for a ratio the
    floor itself cannot reach: then no work on these kernels in numpy gets
    there, the arithmetic counted at numpy's measured costs being slower).
    With the map's ``size`` (cells) and ``floor["stages"]``, a ratio the map
    misses though the floor reaches it gets a clause too (:func:`_missed`:
    the time budget it leaves and the measured stages that exceed it)."""
    fl = floor["numpy_floor_cells_per_s"]
    clauses = []
    for key, want, base, name in (("control", TARGET_VS_CONTROL, ctrl_rate,
                                   "per-cell python-control"),
                                  ("eigvals", TARGET_VS_EIGVALS, eig_rate,
                                   "batched eigvals")):
        need = want * base
        floor[f"needed_cells_per_s_vs_{key}"] = need
        floor[f"reached_vs_{key}"] = bool(rate >= need)
        floor[f"floor_reaches_vs_{key}"] = bool(fl >= need)
        if fl < need:
            clauses.append(
                f"{want:g}x {name} ({base:.3g} cells/s) needs {need:.3g} cells/s, "
                f"{need / fl:.1f}x the numpy floor {fl:.3g} (map {rate:.3g}): out of "
                f"reach of these kernels in numpy")
        elif rate < need and size and floor.get("stages"):
            clauses.append(_missed(floor, want, name, base, need, rate, size))
    if clauses:
        floor["bound"] += "; " + "; ".join(clauses)


def _missed(floor, want, name, base, need, rate, size):
    """The clause of :func:`_targets` for a ratio the map misses though its
    numpy floor reaches it: the CPU budget ``size / need``, the map's CPU
    time, its required stages' measured times (the four largest named) and
    their counted work at numpy's costs: the gap between the two is not
    arithmetic but numpy's per-expression temporaries and memory traffic
    (each kernel expression allocates and walks its arrays), which the
    floor does not price."""
    budget = 1e3 * size / need
    req = sorted(((k, v["cpu_ms"]) for k, v in floor["stages"].items() if v["required"]),
                 key=lambda kv: -kv[1])
    tot = sum(v for _, v in req)
    top = ", ".join(f"'{k}' {v:.1f}" for k, v in req[:4])
    return (f"{want:g}x {name} ({base:.3g} cells/s) needs {need:.3g} cells/s, "
            f"{budget:.1f} ms CPU for {size} cells; missed (map "
            f"{floor['unprofiled_map_cpu_ms']:.1f} ms CPU, {rate:.3g} cells/s): its "
            f"required stages measure {tot:.1f} ms ({top} ms), {tot - budget:.1f} ms over "
            f"that budget, against {floor['numpy_floor_ms']:.1f} ms for their counted "
            f"work at numpy's costs (the rest: numpy's temporaries and memory traffic)")


def _minor_faults():
    """The process's minor page faults so far (``getrusage`` ``ru_minflt``;
    0 where the platform has no :mod:`resource`)."""
    try:
        import resource
    except ImportError:  # not POSIX
        return 0
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _interleaved(sides, rounds):
    """Round by round, every side of ``sides`` (name -> function) once, in
    order; per side its best wall and best CPU time (:func:`time.process_time`)
    over the rounds, its median wall time, the minor page faults of each call
    (:func:`_minor_faults`) and its last result.  A load burst then falls on
    the sides of the same rounds alike, and each side's best round is kept."""
    got = {k: {"wall": [], "cpu": [], "faults": []} for k in sides}
    out = {}
    for _ in range(max(1, rounds)):
        for k, fn in sides.items():
            f0, c0, t0 = _minor_faults(), time.process_time(), time.perf_counter()
            out[k] = fn()
            w, c = time.perf_counter() - t0, time.process_time() - c0
            got[k]["faults"].append(_minor_faults() - f0)
            got[k]["wall"].append(w)
            got[k]["cpu"].append(c)
    return {k: {"wall": min(v["wall"]), "cpu": min(v["cpu"]),
                "median_wall": float(np.median(v["wall"])), "faults": v["faults"],
                "result": out[k]} for k, v in got.items()}


#: What ``maps[i]`` times and how (scripts/bench.py's ``maps_timing``).
TIMING = (
    "Each map and its per-cell python-control baseline in interleaved rounds (a "
    "round: the map once, python-control once on its subsample), best of "
    "--maps-repeat rounds per side, wall and CPU time (time.process_time) alike: a "
    "load burst of the shared machine falls on the rounds of both sides, and a "
    "disturbed control reading (697 against ~1 350 cells/s, session 19) no longer "
    "stands alone against a quiet map reading. The eigvals route's rounds follow, "
    "apart: its stacked matrices take and free tens of MB, and interleaved with it "
    "the rcm/human map faulted ~1 950 pages in again every round even with the "
    "programs' heap setting. "
    "speedup_* are wall ratios, cpu_speedup_* CPU ratios (CPU time leaves out the "
    "waits for a core of a loaded machine: the figure to quote there); "
    "control_cells_per_s_median beside the best shows how disturbed the control "
    "rounds were. minor_faults_per_map: the median over the rounds of the map's "
    "minor page faults (getrusage ru_minflt, load-independent). maps[i] is measured "
    "with the programs' heap setting (analysis.heap.keep_freed_heap, what "
    "scripts/gain_map.py runs with: the JSON's 'heap'); maps[i].library_default the "
    "same map and baselines earlier in this process, before that setting, on glibc's "
    "default thresholds (what a library user calling gain_map gets), null where this "
    "process could not measure it (the setting already made, or MALLOC_* variables "
    "set: 'heap').")


def _setup_map(task, user, n, control_cells, eig_cells, seed):
    """The map, its two baselines' functions and their cells (:func:`bench_map`)."""
    from analysis.gainmap import gain_map
    from analysis.spectral import _spectral_radius
    from models.params import paper_design
    from symbolic import closed_loop

    x, y = paper_map_axes(task, user, n)
    sp = paper_map_spacing(task, user)
    gain_map(task, user, x=x[:3] + (4,), y=y[:3] + (4,), boundary=False,
             y_spacing=sp)  # warm

    def run_map():
        return gain_map(task, user, x=x, y=y, boundary=False, y_spacing=sp)

    m = run_map()  # warm at full size; its cells pick the subsamples
    size = m.stable.size
    F, K = (a.ravel() for a in np.meshgrid(m.x, m.y))
    p = paper_design(task, user)
    p.pop("force")
    p.pop("k_d")
    rng = np.random.default_rng(seed)
    rho = m.spectral_radius.ravel()
    near = np.flatnonzero(np.abs(rho - 1.0) < 0.02)
    if near.size > 500:
        near = rng.choice(near, 500, replace=False)
    cells = np.union1d(rng.choice(size, min(eig_cells, size), replace=False), near)
    ctrl = rng.choice(size, min(control_cells, size), replace=False)
    closed_loop(task, user, force=float(F[0]), k_d=float(K[0]), **p).poles()  # warm

    def run_eig():
        return _spectral_radius(task, user, method="eigvals", force=F[cells],
                                k_d=K[cells], **p)[0]

    def run_ctrl():
        return np.array([np.abs(closed_loop(task, user, force=float(F[i]),
                                            k_d=float(K[i]), **p).poles()).max()
                         for i in ctrl])

    return dict(x=x, y=y, sp=sp, m=m, size=size, F=F, K=K, p=p, near=near,
                cells=cells, ctrl=ctrl, sides={"map": run_map, "control": run_ctrl,
                                               "eigvals": run_eig})


def _rates(t, size, n_eig, n_ctrl):
    """Rates and ratios of one :func:`_interleaved` measurement."""
    tm, te, tc = t["map"], t["eigvals"], t["control"]
    rate, eig_rate, ctrl_rate = size / tm["wall"], n_eig / te["wall"], n_ctrl / tc["wall"]
    return {
        "cells_per_s": rate,
        "speedup_vs_control": rate / ctrl_rate,
        "speedup_vs_eigvals": rate / eig_rate,
        # the same ratios on CPU time (each side's best process CPU): on a
        # loaded machine the wall ratio favours whichever side waited longer
        # for a core
        "cpu_speedup_vs_control": _ratio(tc["cpu"] / n_ctrl, tm["cpu"] / size),
        "cpu_speedup_vs_eigvals": _ratio(te["cpu"] / n_eig, tm["cpu"] / size),
        "control_cells_per_s": ctrl_rate,
        "control_cells_per_s_median": n_ctrl / tc["median_wall"],
        "control_cpu_cells_per_s": _ratio(n_ctrl, tc["cpu"]),
        "eigvals_cells_per_s": eig_rate,
        "map_s": tm["wall"],
        "map_cpu_s": tm["cpu"],
        "cpu_cells_per_s": _ratio(size, tm["cpu"]),
        "minor_faults_per_map": float(np.median(tm["faults"])),
        "minor_faults_per_map_range": [int(min(tm["faults"])), int(max(tm["faults"]))],
    }


def _same_answers(a, b):
    """Bitwise the same map (radius, stable, proved, method)."""
    return bool(np.array_equal(a.spectral_radius, b.spectral_radius, equal_nan=True)
                and np.array_equal(a.stable, b.stable)
                and np.array_equal(a.proved, b.proved) and a.method == b.method)


def bench_map(task, user, n=200, repeat=3, control_cells=100, eig_cells=1500, seed=0,
              flops=None, costs=None, floor=True):
    """One paper map: rates, ratios, agreement with the eigenvalue route.

    The map and its baselines in ``repeat`` interleaved rounds
    (:func:`_interleaved`, :data:`TIMING`).  ``floor=False``: the rates,
    ratios and faults alone (``library_default``'s keys of
    :func:`bench_maps`), with the map itself under ``"_map"``.
    """
    from symbolic import plant_arrays

    s = _setup_map(task, user, n, control_cells, eig_cells, seed)
    size, cells, ctrl = s["size"], s["cells"], s["ctrl"]
    sides = s["sides"]
    # the map and python-control interleaved; the eigvals route apart, after:
    # interleaved with it, the rcm/human map faulted ~1 950 pages in again
    # every round even with the programs' heap setting (0-499 beside
    # python-control; its stacked matrices take and free tens of MB)
    t = _interleaved({k: sides[k] for k in ("map", "control")}, repeat)
    t.update(_interleaved({"eigvals": sides["eigvals"]}, repeat))
    rates = _rates(t, size, cells.size, ctrl.size)
    m = t["map"]["result"]
    if not floor:
        return {**rates, "_map": m}
    fl = map_floor(task, user, s["x"], s["y"], s["sp"], t["map"]["cpu"], repeat, costs)
    A = plant_arrays(task, user, force=s["F"][cells], k_d=s["K"][cells], **s["p"]).A
    t_eig_only, _ = _best(lambda: np.linalg.eigvals(A), repeat)
    rho = m.spectral_radius.ravel()
    r_eig, r_ctrl = t["eigvals"]["result"], t["control"]["result"]
    states = int(A.shape[-1])
    flops = machine_flops_per_s() if flops is None else flops
    found = re.search(r"\((\d+) of \d+ cells fell back", m.method)
    nfb = int(found.group(1)) if found else 0
    _targets(fl, rates["cells_per_s"], rates["eigvals_cells_per_s"],
             rates["control_cells_per_s"], size)
    return {
        "task": task, "user": user, "cells": int(size), "states": states,
        "y_spacing": s["sp"],
        **rates,
        "limit_cells_per_s": flops / _limit_flops_per_cell(states),
        "eigvals_only_cells_per_s": cells.size / t_eig_only,
        "compared_cells": int(cells.size),
        "compared_control_cells": int(ctrl.size),
        "compared_near_boundary_cells": int(s["near"].size),
        "max_abs_diff_vs_eigvals": float(np.abs(rho[cells] - r_eig).max()),
        "stable_mismatches_vs_eigvals": int(np.sum((rho[cells] < 1.0) != (r_eig < 1.0))),
        "max_abs_diff_vs_control": float(np.abs(rho[ctrl] - r_ctrl).max()),
        "fallback_cells": nfb,
        "method": m.method,
        "floor": fl,
        "_map": m,
    }


#: The four paper maps, in the benchmark's order.
PAPER_MAPS = (("rcm", "perfect"), ("rcm", "human"), ("path", "perfect"), ("path", "human"))


def bench_maps(n=200, repeat=3, control_cells=100, eig_cells=1500, library_default=True):
    """:func:`bench_map` for the four paper maps (a list), with the programs'
    heap setting (:func:`analysis.heap.keep_freed_heap`, made here if not yet).

    ``library_default``: first the four maps' rates, ratios and faults on
    glibc's default thresholds (``floor=False``), then the setting, then the
    four full measurements; each map's first measurement under its
    ``library_default`` (with ``identical_answers``: the two maps bitwise the
    same), ``None`` where this process cannot measure it: the setting already
    made (it cannot be undone) or glibc's ``MALLOC_*`` variables set
    (:func:`analysis.heap.heap_setting`).  ``library_default=False``: the
    setting and the full measurements only.
    """
    from analysis import heap

    flops = machine_flops_per_s()
    cr = _cost_repeat(repeat)
    costs = (numpy_costs(repeat=cr), numpy_costs(65536, repeat=cr))
    before = heap.heap_setting()
    default = None
    if library_default and not before["kept"] and not before["malloc_env"]:
        default = [bench_map(task, user, n, repeat, control_cells, eig_cells, flops=flops,
                             costs=costs, floor=False) for task, user in PAPER_MAPS]
    heap.keep_freed_heap()
    maps = [bench_map(task, user, n, repeat, control_cells, eig_cells, flops=flops,
                      costs=costs) for task, user in PAPER_MAPS]
    for i, mp in enumerate(maps):
        m = mp.pop("_map")
        if default is None:
            mp["library_default"] = None
            continue
        d = default[i]
        d["identical_answers"] = _same_answers(d.pop("_map"), m)
        mp["library_default"] = d
    return maps


def bench_monte_carlo(n=100_000, repeat=1, radius_n=2000, check_n=2000):
    """Samples per second of ``monte_carlo_human("path", n)`` (serial).

    The certified decision alone (the default, ``radius=False``): wall and
    CPU (``time.process_time``) rates over ``n`` samples; beside it, in the
    same process, the rate with the spectral radius (``radius=True``, the
    former default) on ``radius_n`` samples, and on ``check_n`` samples of
    the paper population at ``k_d = 0.3`` (which splits it) the decision
    against ``numpy.linalg.eigvals`` of every sample's closed-loop matrix.
    """
    from analysis.sweep import SerialExecutor, monte_carlo_human
    from symbolic.plants import plant_arrays

    ex = SerialExecutor()
    monte_carlo_human("path", 50, seed=1, executor=ex)  # warm
    best = None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        res = monte_carlo_human("path", n, seed=0, executor=ex)
        w, c = time.perf_counter() - t0, time.process_time() - c0
        if best is None or w < best[0]:
            best = (w, c)
    out = {"monte_carlo_samples_per_s": n / best[0],
           "monte_carlo_cpu_samples_per_s": n / best[1],
           "monte_carlo_samples": int(n), "monte_carlo_method": res.method,
           "monte_carlo_undecided": int(res.n_undecided)}
    if radius_n:
        t, _ = _best(lambda: monte_carlo_human("path", radius_n, seed=0, executor=ex,
                                               radius=True), 1)
        out["monte_carlo_radius_samples_per_s"] = radius_n / t
        out["monte_carlo_radius_samples"] = int(radius_n)
    if check_n:
        mc = monte_carlo_human("path", check_n, seed=2, k_d=0.3, executor=ex)
        ref = np.empty(check_n, dtype=bool)
        for d in np.unique(mc.samples["human_delay"]):
            s = mc.samples["human_delay"] == d
            A = plant_arrays("path", "human", human_gain=mc.samples["human_gain"][s],
                             force=mc.samples["force"][s], human_delay=float(d),
                             **mc.fixed).A
            ref[s] = np.abs(np.linalg.eigvals(A)).max(axis=-1) < 1.0
        out["monte_carlo_check"] = {
            "samples": int(check_n), "k_d": 0.3, "stable": int(mc.stable.sum()),
            "mismatches_vs_eigvals": int(np.count_nonzero(ref != mc.stable)),
            "undecided": int(mc.n_undecided)}
    return out


def bench_gate(repeat=3, path=None):
    """Seconds of the margin gate on ``designs/paper.toml`` (in process;
    ``path``: another designs file, scripts/bench.py's ``--gate-file``)."""
    import warnings

    from analysis.gate import check_designs, load_designs

    if path is None:
        path = os.path.join(_ROOT, "designs", "paper.toml")
    designs = load_designs(path).designs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        t_first, _ = _best(lambda: check_designs(designs), 1)
        t, checks = _best(lambda: check_designs(designs), repeat)
    return {"gate_paper_s": t, "gate_paper_first_s": t_first,
            "gate_paper_designs": len(checks)}


def bench_human_memory(n):
    """Peak memory and time of an ``n`` x ``n`` path/human map (default
    axes), in a fresh process: peak traced memory (:mod:`tracemalloc`,
    numpy's buffers included), and the process's peak resident set
    (``ru_maxrss``) with the resident set before the map (interpreter and
    libraries) beside it."""
    import json
    import subprocess
    import sys

    code = f"""
import json, resource, time, tracemalloc
from bench.bench_maps import paper_map_axes
from analysis.gainmap import gain_map
x, y = paper_map_axes("path", "human", {int(n)})
gain_map("path", "human", x=x[:3] + (4,), y=y[:3] + (4,), boundary=False)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
tracemalloc.start()
t0 = time.perf_counter()
m = gain_map("path", "human", x=x, y=y, boundary=False)
dt = time.perf_counter() - t0
peak = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
print(json.dumps(dict(peak=peak, rss=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                      base=base, cells=int(m.stable.size), seconds=dt)))
"""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(_ROOT), MPLBACKEND="Agg")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                       text=True, check=True)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    return {"human_map_peak_memory_mb": r["peak"] / 2**20,
            "human_map_peak_rss_mb": r["rss"] / 1024.0,
            "human_map_rss_before_mb": r["base"] / 1024.0,
            "human_map_cells": int(r["cells"]), "human_map_seconds": r["seconds"]}
