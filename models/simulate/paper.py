"""The paper's runs: the path trials of Tables I-II and the four RCM runs of
Figs. 2-5."""

from __future__ import annotations

import numpy as np

from .run import simulate

__all__ = ["paper_path_trials", "paper_rcm_runs"]


# --------------------------------------------------------------------------
# the paper's runs (Tables I-II, Figs. 2-5)
# --------------------------------------------------------------------------
def paper_path_trials(k_d, *, c_taus=(0.0, 0.3, 0.6), seeds=(0, 1, 2),
                      progress=None, **kwargs):
    """The path task in cooperative mode, as in Tables I (k_d = 0) and II.

    One batch: ``c_tau`` along axis 0, seeds (trials) along axis 1, every
    other parameter the documented default (one operator model for all
    cells).

    Returns
    -------
    (SimulationResult, dict)
        The batch, and per ``c_tau`` the mean and sample standard deviation
        (``ddof=1``) over the trials of the execution time (s), the error
        area (px), and the mean distance (m): keys ``c_tau``,
        ``time_mean_s``, ``time_std_s``, ``error_mean_px``,
        ``error_std_px``, ``distance_mean_m``, ``distance_std_m``,
        ``completed``, ``diverged``.
    """
    ct = np.asarray(c_taus, dtype=float)[:, None]
    sd = np.asarray(seeds)[None, :]
    r = simulate("path", "human", k_d=k_d, c_tau=ct, seed=sd,
                 progress=progress, **kwargs)
    m = r.metrics
    dd = 1 if sd.size > 1 else 0
    table = dict(
        c_tau=ct[:, 0],
        time_mean_s=m["execution_time"].mean(axis=1),
        time_std_s=m["execution_time"].std(axis=1, ddof=dd),
        error_mean_px=m["area_px"].mean(axis=1),
        error_std_px=m["area_px"].std(axis=1, ddof=dd),
        distance_mean_m=m["mean_distance"].mean(axis=1),
        distance_std_m=m["mean_distance"].std(axis=1, ddof=dd),
        completed=m["completed"].all(axis=1),
        diverged=r.diverged.any(axis=1),
    )
    return r, table


def paper_rcm_runs(*, revolutions=5.0, initial_error=0.0, seed=0,
                   progress=None):
    """The four RCM runs of Figs. 2-5 (open/closed loop, autonomous/cooperative).

    Open loop ``k_d = 0``; closed loop the paper's ``k_d`` (0.5 autonomous,
    0.08 cooperative); every other parameter the documented default.

    Returns
    -------
    dict
        ``"fig2"`` .. ``"fig5"`` -> SimulationResult.
    """
    runs = {}
    for fig, user, kd in (("fig2", "perfect", 0.0), ("fig3", "human", 0.0),
                          ("fig4", "perfect", None), ("fig5", "human", None)):
        runs[fig] = simulate("rcm", user, k_d=kd, revolutions=revolutions,
                             initial_error=initial_error, seed=seed,
                             progress=progress)
    return runs


