"""Start-up benchmarks: command-line programs and the README's main job,
each a fresh process (``subprocess``), with a warm and with an empty
derivation cache (:mod:`symbolic.cache`).

Every run gets a private cache folder (``VFSTAB_CACHE_DIR``), so the
figures do not depend on the user's own cache: *warm* runs follow one
untimed run that fills it, *uncached* runs start from an empty one (the
first run after an install).  Times are wall-clock seconds, the best of
``repeat`` runs, with the machine's load beside them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["CLI_PROGRAMS", "cli_times", "main_job_times"]

ROOT = Path(__file__).resolve().parents[1]

#: Program -> arguments of the start-up measurement (the issue's examples).
CLI_PROGRAMS = {
    "stable_kd.py": ["--task", "path", "--user", "human", "--json"],
    "margins.py": ["--task", "path", "--user", "human", "--json"],
}


def _env(cache):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg",
               VFSTAB_CACHE_DIR=str(cache))
    env.pop("VFSTAB_NO_CACHE", None)
    return env


def _run(args, cache):
    """Wall time of one ``python scripts/<args>`` process (raises on a
    non-zero exit, with its stderr)."""
    cmd = [sys.executable, str(ROOT / "scripts" / args[0]), *args[1:]]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, env=_env(cache), stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} exited {p.returncode}: {p.stderr[-2000:]}")
    return dt


def _best_of(args, repeat, *, warm):
    """Best of ``repeat`` runs, each in a new empty cache folder
    (``warm=False``) or all in one folder filled by an untimed run."""
    best = float("inf")
    with tempfile.TemporaryDirectory(prefix="vfstab-bench-") as tmp:
        if warm:
            _run(args, tmp)
        for i in range(repeat):
            cache = tmp if warm else os.path.join(tmp, f"empty{i}")
            best = min(best, _run(args, cache))
    return best


def cli_times(repeat=3, programs=None):
    """Start-up plus work of the command-line programs, in fresh processes.

    Parameters
    ----------
    repeat : int
        Runs per figure (the best counts).
    programs : dict, optional
        Program -> arguments (default :data:`CLI_PROGRAMS`).

    Returns
    -------
    dict
        ``cli_cold_s``: program -> seconds of a new process with a warm
        derivation cache (the issue's "cold CLI call"); ``cli_uncached_s``:
        the same with an empty cache; ``cli_load_average``: the 1-minute
        load before the runs.
    """
    programs = CLI_PROGRAMS if programs is None else programs
    load = os.getloadavg()[0]
    warm = {name: _best_of([name, *a], repeat, warm=True) for name, a in programs.items()}
    cold = {name: _best_of([name, *a], repeat, warm=False) for name, a in programs.items()}
    return {"cli_cold_s": warm, "cli_uncached_s": cold,
            "cli_load_average": float(load)}


def main_job_times(n=200, repeat=1, uncached_repeat=1):
    """The README's main job, ``python scripts/gain_map.py --out DIR``
    (``--n n``: 200 is the README's), in fresh processes.

    Returns
    -------
    dict
        ``main_job_s`` (warm derivation cache), ``main_job_uncached_s``
        (empty cache), ``main_job_n`` and ``main_job_load_average``.
    """
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="vfstab-bench-out-") as out:
        args = ["gain_map.py", "--out", out, "--no-progress", "--n", str(n)]
        warm = _best_of(args, repeat, warm=True)
        cold = _best_of(args, uncached_repeat, warm=False)
    return {"main_job_s": warm, "main_job_uncached_s": cold, "main_job_n": int(n),
            "main_job_load_average": float(load)}
