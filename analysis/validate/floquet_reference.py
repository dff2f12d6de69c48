"""The Floquet reference of a full-simulator case on the sine path.

The boundary and Floquet exponents of the simulator's own periodic orbit
(:func:`analysis.orbit_floquet.sine_orbit_check`) at the simulator's bracket
ends, and the criterion :data:`FLOQUET_CRITERION` by which they resolve a
case; run in a process pool over the cases (:func:`_floquet_many`).
"""

from __future__ import annotations

import math

import numpy as np

from .cases import _CASE_KEYWORDS

__all__ = ["FLOQUET_CRITERION"]


#: How a full-simulator case on the sine path is resolved (module notes).
FLOQUET_CRITERION = (
    "resolved by the Floquet analysis (analysis.orbit_floquet) when the largest Floquet "
    "exponent of the simulator's periodic orbit is < 0 at the simulator's stable bracket "
    "end and > 0 at its unstable end (the simulated growth and the predicted "
    "multipliers agree in sign at both ends)")


def _floquet_resolve(user, design, g_lo, g_hi, settle_s=0.0, horizon_s=1.0, human=None):
    """Floquet reference of one sine-path case: ``(kd_floquet, (exp_lo,
    exp_hi), resolved, note)``; the exponents ``ln rho / period`` (1/s) at
    the simulator's bracket ends ``g_lo`` (stable there) and ``g_hi``.
    ``resolved`` is None when the orbit model has no such operator (then
    the case takes the growth-rate check of the cone's cases).

    The reference is the Floquet analysis of the simulator's own periodic
    orbit (:func:`analysis.orbit_floquet.sine_orbit_check`); for the
    operator, at constant push with the push variation's frozen shift over
    the measured window ``[settle_s, horizon_s]``
    (:func:`analysis.full_model.frozen_push_shift`), tremor left out."""
    from analysis.orbit_floquet import sine_orbit_check

    shift = 0.0
    if user == "human":
        from models.users import HumanModel

        from ..full_model import frozen_push_shift

        human = HumanModel() if human is None else human
        if human.sees != "display" or human.has_arm or human.force_noise:
            return math.nan, (math.nan, math.nan), None, (
                "no Floquet reference (the orbit model has the display operator "
                "without arm or force noise)")
        shift = frozen_push_shift("path", human, settle_s=settle_s, horizon_s=horizon_s,
                                  force=design["force"])
    kw = {k: v for k, v in design.items() if k in _CASE_KEYWORDS}
    if user == "perfect":
        kw = {k: v for k, v in kw.items() if k not in ("human_gain", "human_delay")}
    try:
        kf, ex, _b = sine_orbit_check(user, (g_lo, g_hi), push_shift=shift, **kw)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return math.nan, (math.nan, math.nan), False, f"unresolved: no Floquet orbit ({exc})"
    ex = (float(ex[0]), float(ex[1]))
    if _b.kind != "crossing":
        # the stable window ends with the orbit itself: no crossing to compare
        # the twins' bracket with (the simulator's own verdict on periodicity
        # is scripts/sine_periodicity.py)
        return kf, ex, False, f"unresolved by the twins: Floquet reading: {_b.bifurcation}"
    if ex[0] < 0.0 < ex[1]:
        return kf, ex, True, ("resolved by the Floquet multipliers at both bracket ends "
                              f"({_b.bifurcation})")
    if not (math.isfinite(ex[0]) and math.isfinite(ex[1])):
        return kf, ex, False, (
            "unresolved: no Floquet exponent at a bracket end (the orbit's Newton "
            f"iteration stalled there; exponents {ex[0]:+.3g}, {ex[1]:+.3g} /s)")
    return kf, ex, False, (
        f"unresolved: the Floquet exponents at the bracket ends ({ex[0]:+.3g}, "
        f"{ex[1]:+.3g} /s) do not match the simulator (stable, unstable)")


def _floquet_resolve_args(args):
    return _floquet_resolve(*args)


def _floquet_many(jobs, workers):
    """:func:`_floquet_resolve` over ``jobs`` (argument tuples), in a process
    pool of ``workers`` when there are several."""
    if workers <= 1 or len(jobs) < 2:
        return [_floquet_resolve(*a) for a in jobs]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(_floquet_resolve_args, jobs))
