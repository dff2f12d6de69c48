#!/usr/bin/env python
"""Simulator benchmark: a batch of 1000 path-task runs, in one process and
split over worker processes, against the per-step scalar Python loop of the
same model, side by side; prints one JSON object (see
bench.simulation.benchmark_simulation)."""

import json
import os
import sys

# one BLAS/OpenMP thread, as scripts/bench.py (set before numpy is imported)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

from analysis._cli import Parser, run_main  # noqa: E402
from bench.simulation import benchmark_simulation  # noqa: E402


def main(argv=None):
    p = Parser(prog="bench_sim.py", description=__doc__.split("\n")[0])
    p.add_argument("--n-batch", type=int, default=1000, dest="n_batch")
    p.add_argument("--n-baseline", type=int, default=4, dest="n_baseline")
    p.add_argument("--duration", type=float, default=12.0)
    p.add_argument("--repeat", type=int, default=7,
                   help="best of N, the configurations alternating (default 7)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes of the split configuration (default min(2, CPUs))")
    a = p.parse_args(argv)
    try:
        out = benchmark_simulation(a.n_batch, n_baseline=a.n_baseline,
                                   duration=a.duration, repeat=a.repeat,
                                   workers=a.workers)
    except ValueError as exc:
        p.error(str(exc))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main, "bench_sim.py"))
