"""Benchmark of the robust ``k_d`` set over an operator box (issue 13).

The 47-state path/human loop at the tick rate (``sensor_period =
sensor_latency = servo_period``: the Edge Theorem applies, see
:mod:`analysis.robust`) over the arm box mass 0.5-1.5 kg, damping 2-50
N s/m, stiffness 100-1000 N/m, against dense sampling of the same box: the
intersection of the exact point sets of an ``n x n x n`` grid of operators
(``analysis.robust._sampled_method``), which only gives the necessary side.
The difference of the two upper boundaries is reported beside the times
(0 when the worst operator is a grid point, as a vertex is).

The same box on the paper's lifted loop (camera every 10 ticks, 47 states):
``robust_kd_lifted_s``, the certified set by branch and bound
(:mod:`analysis.robust_bnb`), beside the dense grid's time and the
difference of the upper ends (the grid misses the interior worst operator).
Dense sampling at equal accuracy is extrapolated, not run: the grid's excess
over the certified end falls with the square of its spacing (an interior
minimum), so a grid side ``n_eq = 1 + (n - 1) sqrt(excess / tol)`` reaches
the tolerance, at ``(n_eq / n)^3`` times the measured grid's time
(``robust_kd_lifted_dense_equal_accuracy_s_est``; an estimate, and such a
grid would still certify nothing).

The same lifted box with the controller's 5 Hz force filter
(``robust_kd_filter_*``): no closed form, the family from the tick model
(:mod:`analysis.robust_ctrl`), certified by the same branch and bound; its
time beside the closed-form lifted box's (``robust_kd_filter_ratio``, the
two measured in one run).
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
    lifted = _bench_lifted(max(1, min(repeat, 2)), n_dense)
    lifted.update(_bench_filter(lifted["robust_kd_lifted_s"]))
    return {**lifted,
        "robust_kd_s": t_rob,
        "robust_kd_dense_s": t_dense,
        "robust_kd_dense_ratio": t_dense / t_rob,
        "robust_kd_dense_operators": n_ops,
        "robust_kd_method": res.method,
        "robust_kd_certified": bool(res.certified),
        "robust_kd_upper": hi_rob,
        "robust_kd_dense_upper_diff": abs(hi_dense - hi_rob),
    }


def _bench_lifted(repeat, n_dense):
    """The lifted loop's keys (see the module docstring)."""
    from analysis import robust, stable_kd_intervals
    from analysis.stability import _design

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        c0 = time.process_time()
        t_bnb, res = _best(lambda: stable_kd_intervals("path", "human", **ROBUST_BOX), repeat)
        cpu_bnb = (time.process_time() - c0) / repeat
        design = _design("path", "human", {}, func="bench", exclude=("k_d",))
        t_dense, (dense, n_ops, _) = _best(
            lambda: robust._sampled_method("path", "human", design, tuple(ROBUST_BOX),
                                           ROBUST_BOX, n_grid=n_dense), 1)
    hi = res.intervals[0][1] if res.intervals else math.nan
    hi_dense = dense[0]["hi"] if dense else math.nan
    excess = hi_dense - hi
    tol = res.tolerance
    n_eq = 1.0 + (n_dense - 1) * math.sqrt(max(excess, 0.0) / tol)
    t_eq = t_dense * (n_eq / n_dense) ** 3
    worst = res.worst[0]["operator"] if res.worst else None
    return {
        "robust_kd_lifted_s": t_bnb,
        "robust_kd_lifted_cpu_s": cpu_bnb,
        "robust_kd_lifted_method": res.method,
        "robust_kd_lifted_certified": bool(res.certified),
        "robust_kd_lifted_upper": hi,
        "robust_kd_lifted_tolerance": tol,
        "robust_kd_lifted_worst": worst,
        "robust_kd_lifted_dense_s": t_dense,
        "robust_kd_lifted_dense_operators": n_ops,
        "robust_kd_lifted_dense_upper_excess": excess,
        "robust_kd_lifted_dense_equal_accuracy_n_est": n_eq,
        "robust_kd_lifted_dense_equal_accuracy_s_est": t_eq,
        "robust_kd_lifted_dense_ratio_est": t_eq / t_bnb,
    }


def _bench_filter(t_lifted):
    """The lifted box with a 5 Hz force filter (see the module docstring)."""
    from analysis import stable_kd_intervals

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        c0 = time.process_time()
        t, res = _best(lambda: stable_kd_intervals("path", "human", force_filter_hz=5.0,
                                                   **ROBUST_BOX), 1)
        cpu = time.process_time() - c0
    return {
        "robust_kd_filter_s": t,
        "robust_kd_filter_cpu_s": cpu,
        "robust_kd_filter_method": res.method,
        "robust_kd_filter_certified": bool(res.certified),
        "robust_kd_filter_upper": res.intervals[0][1] if res.intervals else math.nan,
        "robust_kd_filter_ratio": t / t_lifted,
    }
