"""Start-up benchmarks: the README's main job and command-line programs,
each a fresh process (``subprocess``), with a warm and with an empty
derivation cache (:mod:`symbolic.cache`).

*Warm* runs use the cache of this environment (``VFSTAB_CACHE_DIR`` or the
platform's folder) after one untimed main job, which fills it for every
task and user; *uncached* runs each get a new empty private folder (the
first run after an install: the paper's models then come from the code
shipped with the package, :mod:`symbolic.cache`); *derived* runs get an
empty folder and ``VFSTAB_SHIPPED=0``, so they derive in sympy (what an
empty cache cost before that code shipped).  Times are wall-clock seconds,
the best of ``repeat`` runs, with the machine's load beside them; the
validation's run also reports its CPU time (user + system of the child).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["CLI_PROGRAMS", "startup_times", "validate_time"]

ROOT = Path(__file__).resolve().parents[1]

#: Program -> arguments of the start-up measurement (the issue's examples,
#: and the margin gate on the paper's designs).
CLI_PROGRAMS = {
    "stable_kd.py": ["--task", "path", "--user", "human", "--json"],
    "margins.py": ["--task", "path", "--user", "human", "--json"],
    "check_margins.py": [str(ROOT / "designs" / "paper.toml")],
}


def _child_cpu():
    """User + system CPU seconds of this process's waited-for children
    (``None`` where :mod:`resource` is missing, e.g. Windows)."""
    try:
        import resource
    except ImportError:
        return None
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run_timed(args, cache=None, shipped=True):
    """``(wall, cpu)`` seconds of one ``python scripts/<args>`` process in
    the cache folder ``cache`` (``None``: this environment's), with the
    shipped derivations or without (``VFSTAB_SHIPPED=0``); raises on a
    non-zero exit, with its stderr."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    if cache is not None:
        env["VFSTAB_CACHE_DIR"] = str(cache)
        env.pop("VFSTAB_NO_CACHE", None)
    env.pop("VFSTAB_SHIPPED", None)
    if not shipped:
        env["VFSTAB_SHIPPED"] = "0"
    cmd = [sys.executable, str(ROOT / "scripts" / args[0]), *args[1:]]
    c0 = _child_cpu()
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    c1 = _child_cpu()
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} exited {p.returncode}: {p.stderr[-2000:]}")
    return dt, (None if c0 is None else c1 - c0)


def _run(args, cache=None, shipped=True):
    """Wall time of :func:`_run_timed`."""
    return _run_timed(args, cache, shipped)[0]


def _best(args, repeat, *, uncached, shipped=True):
    """Best wall time of ``repeat`` runs (:func:`_best_timed`)."""
    return _best_timed(args, repeat, uncached=uncached, shipped=shipped)[0]


def _best_timed(args, repeat, *, uncached, shipped=True):
    """``(wall, cpu)`` of the run with the best wall time of ``repeat``:
    in this environment's cache, or each in a new empty folder (with or
    without the shipped derivations)."""
    if not uncached:
        return min(_run_timed(args) for _ in range(repeat))
    with tempfile.TemporaryDirectory(prefix="vfstab-bench-cache-") as tmp:
        return min(_run_timed(args, os.path.join(tmp, str(i)), shipped=shipped)
                   for i in range(repeat))


def validate_time(repeat=1):
    """``python scripts/validate.py`` at its defaults (the issue's
    validation), in a fresh process with this environment's cache: the best
    wall time of ``repeat`` runs and that run's CPU time (user + system).

    Returns
    -------
    dict
        ``validate_s``, ``validate_cpu_s`` (``None`` without
        :mod:`resource`), ``validate_load_average`` (1-minute, before and
        after).
    """
    load0 = os.getloadavg()[0]
    runs = []
    with tempfile.TemporaryDirectory(prefix="vfstab-bench-val-") as out:
        for _ in range(repeat):
            runs.append(_run_timed(["validate.py", "--out", out, "--no-progress"]))
    wall, cpu = min(runs)
    return {"validate_s": wall, "validate_cpu_s": cpu,
            "validate_load_average": [float(load0), float(os.getloadavg()[0])]}


def startup_times(main_job_n=200, repeat=3, uncached_repeat=1, programs=None):
    """The main job and the programs in fresh processes.

    Parameters
    ----------
    main_job_n : int
        ``gain_map.py --n`` of the main job (200 is the README's
        ``python scripts/gain_map.py --out out``).
    repeat : int
        Warm runs per figure (the best counts).
    uncached_repeat : int
        Runs with an empty cache per figure; 0 leaves those figures out
        (``None``).
    programs : dict, optional
        Program -> arguments (default :data:`CLI_PROGRAMS`).

    Returns
    -------
    dict
        ``main_job_s`` (warm), ``main_job_uncached_s``, ``main_job_n``;
        ``main_job_cpu_s``, ``main_job_uncached_cpu_s``: CPU seconds (user +
        system, the job's worker processes included) of those runs;
        ``cli_cold_s``: program -> seconds of a new process with a warm
        cache (the issue's "cold CLI call"), ``cli_uncached_s`` the same with
        an empty one, ``cli_derived_s`` with an empty one and without the
        shipped derivations (sympy); each also as ``*_cpu_s``, the CPU time
        (user + system) of the same runs; ``startup_load_average``
        (1-minute, before the runs).
    """
    programs = CLI_PROGRAMS if programs is None else programs
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="vfstab-bench-out-") as out:
        job = ["gain_map.py", "--out", out, "--no-progress", "--n", str(main_job_n)]
        _run(job)  # untimed: fills this environment's cache for every pair
        warm = _best_timed(job, repeat, uncached=False)
        cold = _best_timed(job, uncached_repeat, uncached=True) if uncached_repeat \
            else (None, None)
        res = {"main_job_s": warm[0], "main_job_cpu_s": warm[1],
               "main_job_uncached_s": cold[0], "main_job_uncached_cpu_s": cold[1],
               "main_job_n": int(main_job_n)}
    for key, runs, kw in (("cli_cold", repeat, dict(uncached=False)),
                          ("cli_uncached", uncached_repeat, dict(uncached=True)),
                          ("cli_derived", uncached_repeat, dict(uncached=True,
                                                                shipped=False))):
        if not runs:
            res[f"{key}_s"] = res[f"{key}_cpu_s"] = None
            continue
        got = {name: _best_timed([name, *a], runs, **kw) for name, a in programs.items()}
        res[f"{key}_s"] = {name: w for name, (w, _) in got.items()}
        res[f"{key}_cpu_s"] = {name: c for name, (_, c) in got.items()}
    res["startup_load_average"] = float(load)
    return res
