"""Benchmark of the robust ``k_d`` set over an operator box (issue 13).

The 47-state path/human loop at the tick rate (``sensor_period =
sensor_latency = servo_period``: the Edge Theorem applies, see
:mod:`analysis.robust`) over the arm box mass 0.5-1.5 kg, damping 2-50
N s/m, stiffness 100-1000 N/m, against dense sampling of the same box: the
intersection of the exact point sets of an ``n x n x n`` grid of operators
(``analysis.robust._sampled_method``), which only gives the necessary side.
The difference of the two upper boundaries is reported beside the times
(0 when the worst operator is a grid point, as a vertex is).
"""

from __future__ import annotations

import math
import time
import warnings

__all__ = ["ROBUST_BOX", "bench_robust"]

#: The benchmarked arm box (SI units).
ROBUST_BOX = dict(arm_mass=(0.5, 1.5), arm_damping=(2.0, 50.0),
                  arm_stiffness=(100.0, 1000.0))


def _best(fn, repeat):
    best, out = math.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def bench_robust(repeat=3, n_dense=5):
    """``robust_kd_s``, ``robust_kd_dense_s`` and their ratio (dict)."""
    from analysis import stable_kd_intervals
    from analysis import robust
    from analysis.stability import _design
    from models.params import SERVO_PERIOD

    tick = dict(sensor_period=SERVO_PERIOD, sensor_latency=SERVO_PERIOD)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        t_rob, res = _best(lambda: stable_kd_intervals("path", "human", **tick,
                                                       **ROBUST_BOX), repeat)
        design = _design("path", "human", tick, func="bench", exclude=("k_d",))
        axes = tuple(ROBUST_BOX)
        t_dense, (dense, n_ops, _) = _best(
            lambda: robust._sampled_method("path", "human", design, axes, ROBUST_BOX,
                                           n_grid=n_dense), repeat)
    hi_rob = res.intervals[0][1] if res.intervals else math.nan
    hi_dense = dense[0]["hi"] if dense else math.nan
    return {
        "robust_kd_s": t_rob,
        "robust_kd_dense_s": t_dense,
        "robust_kd_dense_ratio": t_dense / t_rob,
        "robust_kd_dense_operators": n_ops,
        "robust_kd_method": res.method,
        "robust_kd_certified": bool(res.certified),
        "robust_kd_upper": hi_rob,
        "robust_kd_dense_upper_diff": abs(hi_dense - hi_rob),
    }
