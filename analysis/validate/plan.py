"""Planning the experiment from the linear model.

The linear model chooses each case's search bracket, sample time, window,
settling and horizon (sections "Horizon" and "Known limit of the linear
model" of :mod:`analysis.validate`); it never decides a simulated verdict.
:func:`loop_delay`, :func:`rotation_angle` (the cone's rotating error
frame) and :func:`linear_model_rotates` (does :mod:`symbolic.plants` model
it?) are public.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from models.params import paper_design

from .._common import _g_from_kd, _kd_from_g, _spectral_radius
from ..stability import stable_kd_intervals_batch

__all__ = ["loop_delay", "rotation_angle", "linear_model_rotates"]


#: Transients must decay by this factor before the growth is measured.
_SETTLE_DECAY = 1e6


def _plant_A(task, user, scalars, arrays, k_d):
    import symbolic

    kw = dict(scalars)
    kw.update(arrays)
    return symbolic.plant_arrays(task, user, kind="closed", k_d=k_d, **kw)


def _plan(task, user, scalars, arrays, kd_star, *, resolution, kappa, max_samples):
    """Per case: dt, window, settle, n_meas, sigma, rho2, theta."""
    pa = _plant_A(task, user, scalars, arrays, kd_star)
    dt = pa.dt
    ev = np.linalg.eigvals(pa.A)                          # (n_case, n)
    mod = np.abs(ev)
    order = np.argsort(-mod, axis=-1)
    ev_s = np.take_along_axis(ev, order, axis=-1)
    mod_s = np.take_along_axis(mod, order, axis=-1)
    theta = np.abs(np.angle(ev_s[:, 0]))
    pair = (theta > 1e-8) & (theta < math.pi - 1e-8)
    drop = np.where(pair, 2, 1)
    nst = mod_s.shape[-1]
    rho2 = np.where(drop < nst, mod_s[np.arange(mod_s.shape[0]), np.minimum(drop, nst - 1)], 0.0)
    g = _g_from_kd(kd_star)
    h = 1e-3
    rp = _spectral_radius(_plant_A(task, user, scalars, arrays, _kd_from_g(g * (1 + h))).A)
    rm = _spectral_radius(_plant_A(task, user, scalars, arrays, _kd_from_g(g * (1 - h))).A)
    sigma = (np.log(rp) - np.log(rm)) / (math.log1p(h) - math.log1p(-h))
    period = np.where(theta > 1e-8, 2 * math.pi / np.maximum(theta, 1e-300), 0.0)
    window = np.maximum(np.ceil(4 * period), 8).astype(int)
    with np.errstate(divide="ignore"):
        n_settle = np.where(rho2 > 0, np.ceil(math.log(_SETTLE_DECAY)
                                              / -np.log(np.minimum(rho2, 1 - 1e-12))), 0)
    n_settle = np.maximum(n_settle, 2 * window)
    n_meas = np.maximum(np.ceil(kappa / (np.maximum(sigma, 1e-300) * resolution)), 8 * window)
    # cap (documented in the result through resolution_g)
    n_settle = np.minimum(n_settle, max_samples // 4).astype(int)
    n_meas = np.minimum(n_meas, max_samples - n_settle).astype(int)
    return dict(dt=dt, window=window, settle=n_settle, meas=n_meas, sigma=sigma,
                rho2=rho2, theta=theta)


def _curvature_windows(plan, arrays, max_samples):
    """The plan of a full-simulator case on the sine path, with windows of
    whole curvature periods.

    Along the sine the loop is periodically time-varying (the curvature
    ``|kappa|`` repeats every half wavelength), and the twin difference's
    envelope is modulated at that period.  An RMS window of a whole number
    ``q`` of periods ``P = arc(lambda / 2) / (c F)`` (the tool moves at
    ``c F`` along the path; ``P`` in samples, rounded up) averages the
    modulation out, so the least-squares slope measures the growth per
    period (the Floquet exponent) rather than where the horizon cuts the
    cycle.  Settling and measuring keep at least 2 and 8 such windows,
    within ``max_samples``.
    """
    from models.tasks import SinePath

    geom = SinePath()
    arc = float(geom.arc_length(0.0, geom.wavelength / 2.0))
    dt = plan["dt"]
    speed = np.asarray(arrays["c"], dtype=float) * np.asarray(arrays["force"], dtype=float)
    P = np.ceil(arc / (speed * dt)).astype(int)
    W = P * np.maximum(1, np.ceil(plan["window"] / P)).astype(int)
    settle = np.minimum(np.maximum(plan["settle"], 2 * W), max_samples // 4)
    meas = np.minimum(np.maximum(plan["meas"], 8 * W), max_samples - settle)
    meas = np.maximum(meas, np.minimum(2 * W, max_samples - settle))
    W = np.minimum(W, meas // 2)
    return dict(plan, window=W.astype(int), settle=settle.astype(int),
                meas=meas.astype(int), curvature_period=P)


def loop_delay(design):
    """Mean age of the error information when the correction acts (s).

    ``tau = T (d + L N + N/2)``: servo delay ``d`` ticks, camera latency
    ``L`` frames of ``N`` ticks, and the mean of the frame hold and of the
    tick's integration (``(N - 1)/2 + 1/2`` ticks).  For an integrating loop
    ``a / s`` with a pure delay ``tau`` the critical loop gain is
    ``a* = pi / (2 tau)`` (phase ``-pi/2 - w tau = -pi`` at ``|L| = 1``),
    the continuous-time approximation of the exact discrete boundary.

    Parameters
    ----------
    design : dict
        ``servo_period``, ``servo_delay``, ``sensor_period``,
        ``sensor_latency`` (s).

    Returns
    -------
    float

    Examples
    --------
    >>> from models.params import paper_design
    >>> round(loop_delay(paper_design("path", "human")) * 1e3, 3)  # ms
    53.333
    >>> round(loop_delay(paper_design("rcm", "perfect")) * 1e3, 3)
    5.0
    """
    T = float(design["servo_period"])
    d = round(float(design["servo_delay"]) / T)
    N = round(float(design["sensor_period"]) / T)
    L = round(float(design["sensor_latency"]) / float(design["sensor_period"]))
    return T * (d + L * N + 0.5 * N)


def rotation_angle(task, design):
    """Turn of the cone's error frame from error sample to correction (rad).

    ``Delta = c F tau`` with ``tau`` = :func:`loop_delay` ``= T (d + L N +
    N/2)`` for the cone (see the module docstring), 0 for the (straight)
    path.

    Examples
    --------
    >>> from models.params import paper_design
    >>> round(rotation_angle("rcm", paper_design("rcm", "perfect")), 6)
    0.005
    """
    if task == "path":
        return 0.0
    return float(design["c"]) * float(design["force"]) * loop_delay(design)


@functools.lru_cache(maxsize=None)
def linear_model_rotates():
    """True if :mod:`symbolic.plants` includes the cone's rotating frame.

    Probe: two cone designs with the same ``c F s`` (so the same loop gain
    per unit ``g``) and speeds ``c F`` of 10 and 1 rad/s, with 10 ticks of
    servo delay; a 1-D model gives them the same boundary ``g*``, a model
    with the rotating error frame boundaries about 6 % apart.

    Returns
    -------
    bool
    """
    b = stable_kd_intervals_batch("rcm", "perfect", servo_delay=10 * paper_design(
        "rcm", "perfect")["servo_period"], force=np.array([2.0, 0.2]),
        error_scale=np.array([1.0, 10.0]))
    g = [_g_from_kd(_first_upper(tuple(p))) for p in b.intervals]
    return bool(abs(g[0] / g[1] - 1.0) > 1e-6)


def _first_upper(pieces):
    """Upper end of the piece containing 0+ (nan if none or if it is 1)."""
    if not pieces or pieces[0][0] > 1e-9 or pieces[0][1] >= 1.0 - 1e-12:
        return math.nan
    return pieces[0][1]


def _target_boundary(pieces, gamma_wide):
    """(kd_star, n_pieces, reason or None) from the linear pieces."""
    if not pieces:
        return math.nan, 0, "no stable k_d in [0, 1)"
    lo, hi = pieces[0]
    if lo > 1e-9:
        return math.nan, len(pieces), (
            "no stable piece contains k_d = 0+ (pieces "
            + ", ".join(f"({a:.6g}, {b:.6g})" for a, b in pieces) + ")")
    if hi >= 1.0 - 1e-12:
        return math.nan, len(pieces), "stable up to k_d = 1: no boundary below 1"
    if len(pieces) > 1:
        nxt = pieces[1][0]
        if _g_from_kd(nxt) <= _g_from_kd(hi) * gamma_wide:
            return math.nan, len(pieces), (
                f"a second stable piece starts at k_d = {nxt:.6g}, inside the "
                f"search bracket of the boundary {hi:.6g}")
    return hi, len(pieces), None
