r"""Force-scheduled ``k_d(F)`` with a constant fixture loop gain: :func:`kd_schedule`.

The rule is described in :mod:`analysis.design`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .loop import _positive, _t99, _unit_gain


@dataclass(frozen=True)
class ForceSchedule:
    """Result of :func:`kd_schedule`: ``k_d(F)`` keeping ``a`` constant.

    Attributes
    ----------
    forces : numpy.ndarray
        Forces (N, or N m for the cone).
    k_d : numpy.ndarray
        Scheduled gains ``g / (1 + g)``.
    g : numpy.ndarray
        ``g(F) = a / (c (1 - c_tau) F s)``.
    loop_gain : float
        The held fixture loop gain ``a`` (1/s).
    spectral_radius : numpy.ndarray
        Closed-loop spectral radius at each force (all equal).
    convergence_time_s : float
        Time to 1/100 at the held loop gain (s).
    dt : float
        Sample time of the (lifted) loop (s).
    max_rho_deviation : float
        ``max |rho(F) - rho(F_0)|`` over the forces (rounding level).
    max_matrix_deviation : float
        ``max |A(F, k_d(F)) - A(F_0, k_d(F_0))|`` relative to ``max |A|``:
        the closed-loop matrix itself is the same at every force.
    """

    forces: np.ndarray
    k_d: np.ndarray
    g: np.ndarray
    loop_gain: float
    spectral_radius: np.ndarray
    convergence_time_s: float
    dt: float
    max_rho_deviation: float
    max_matrix_deviation: float


def kd_schedule(task, user, *, forces, target=None, **params):
    """Force-scheduled ``k_d(F)`` with a constant fixture loop gain.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    forces : array_like
        Forces > 0 (N; N m for the cone).
    target : float, optional
        Fixture loop gain ``a`` to hold (1/s), > 0.  Default: the loop gain
        of the design given by ``params`` (``k_d``, ``force``; missing ones
        from :func:`models.params.paper_design`).
    **params
        Keywords of :func:`symbolic.closed_loop`; ``k_d`` and ``force`` are
        only used for the default ``target``.

    Returns
    -------
    ForceSchedule

    Raises
    ------
    ValueError
        For non-positive forces or target, or ``c_tau = 1`` (no fixture
        loop to schedule).
    TypeError
        For unknown keywords.

    Examples
    --------
    The paper's cooperative path design (``k_d = 0.08`` at 2 N) scheduled
    over 1-4 N: ``k_d`` halves its ``g`` when the force doubles.

    >>> s = kd_schedule("path", "human", forces=[1.0, 2.0, 4.0])
    >>> [round(float(k), 6) for k in s.k_d]
    [0.148148, 0.08, 0.041667]
    >>> s.max_rho_deviation < 1e-12, round(float(s.spectral_radius[0]), 6)
    (True, 0.68917)
    """
    from models.params import paper_design

    from ..stability import MODEL_KEYWORDS

    for key in params:
        if key not in MODEL_KEYWORDS:
            raise TypeError(
                f"kd_schedule() got an unexpected keyword argument {key!r}")
    kw = paper_design(task, user)
    kw.update(params)
    from models._checks import real_array

    F = np.atleast_1d(real_array(forces, "forces", unit="N or N m"))
    if F.ndim != 1 or F.size == 0 or not np.all(np.isfinite(F)) \
            or np.any(F <= 0):
        raise ValueError(f"forces={forces!r} must be finite values > 0")
    import symbolic

    unit = _unit_gain(task, user, kw, F)  # a per unit g at each force
    if np.any(unit <= 0):
        raise ValueError(
            f"c_tau={kw['c_tau']!r} leaves no fixture loop (a = 0): nothing "
            f"to schedule (allowed: c_tau in [0, 1))")
    if target is None:
        a0, _ = symbolic.loop_gains(
            task, user, c=kw["c"], c_tau=kw["c_tau"], k_d=kw["k_d"],
            force=kw["force"], human_gain=kw.get("human_gain", 0.0),
            error_scale=kw.get("error_scale", 1.0))
        target = float(a0)
    target = _positive(target, "target")
    g = target / unit
    k_d = g / (1.0 + g)
    fixed = {k: v for k, v in kw.items() if k not in ("k_d", "force")}
    pa = symbolic.plant_arrays(task, user, kind="closed", k_d=k_d, force=F,
                               **fixed)
    rho = np.max(np.abs(np.linalg.eigvals(pa.A)), axis=-1)
    scale = max(float(np.max(np.abs(pa.A))), np.finfo(float).tiny)
    dev_A = float(np.max(np.abs(pa.A - pa.A[:1]))) / scale
    return ForceSchedule(
        forces=F, k_d=k_d, g=g, loop_gain=target, spectral_radius=rho,
        convergence_time_s=_t99(np.max(rho), pa.dt),
        dt=float(pa.dt), max_rho_deviation=float(np.max(np.abs(rho - rho[0]))),
        max_matrix_deviation=dev_A,
    )
