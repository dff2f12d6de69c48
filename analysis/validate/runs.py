"""One batched simulate round of the validation, and the twin runs' difference.

:func:`_simulate_round` runs every case and gain of a round in one
:func:`models.simulate.simulate` call; with the full simulator it runs twins
(on the reference and ``e0`` off it, same seed) and returns their error
difference at the same position along the reference
(:func:`_twin_difference`).
"""

from __future__ import annotations

import numpy as np

from .._common import _kd_from_g

__all__ = []


def _simulate_round(task, user, scalars, arrays, g_grid, e0, n_samples, dt,
                    stats, model="canonical", human=None):
    """One batched simulate call: cases x gains; returns errors, diverged.

    ``model="full"``: twin runs of the full simulator (see the module
    docstring), the errors returned are the twins' difference.
    """
    from models.simulate import simulate

    from models.tasks import LinePath, SinePath

    kd = _kd_from_g(g_grid)
    kw = {k: np.asarray(v, dtype=float)[:, None] for k, v in arrays.items()}
    duration = n_samples * dt
    extra = {}
    full = model == "full"
    if task == "path":
        # a path long enough that no member reaches its end point (a member
        # that reaches it stops, which would flatten its envelope); the
        # tool's x advances no faster than its arc length
        speed = float(np.max(kw["c"] * kw["force"]))
        length = max(1.0, 2.0 * speed * duration + 0.1)
        extra["path"] = SinePath(end=SinePath().start + length) if full \
            else LinePath(length=length)
    if full:
        # twins: on the reference and e0 off it, same seed (the same
        # operator tremor and push), along a last batch axis
        kw = {k: v[..., None] for k, v in kw.items()}
        e_init = e0[:, None, None] * np.array([0.0, 1.0])
        kd_b = kd[..., None]
        if human is not None and user == "human":
            extra["human"] = human
    else:
        e_init = e0[:, None]
        kd_b = kd
        if human is not None and user == "human":
            extra["human"] = human  # the canonical operator with an arm
    r = simulate(task, user, canonical=not full, k_d=kd_b, initial_error=e_init,
                 duration=duration, progress=False, **extra, **kw, **scalars)
    stats["calls"] += 1
    stats["ticks"] += int(r.options["n_ticks"]) * kd_b.size * (2 if full else 1)
    n_rec = r.errors.shape[0]
    errors = r.errors
    if n_rec < n_samples + 1 and bool(np.all(r.diverged)) \
            and not np.any(r.metrics["completed"]):
        # every member diverged, so the run stopped early: the missing
        # samples are nan (classify_growth: diverged, unstable)
        pad = np.full((n_samples + 1 - n_rec,) + errors.shape[1:], np.nan)
        errors = np.concatenate([errors, pad])
    elif n_rec < n_samples + 1 or np.any(r.metrics["completed"]):
        raise RuntimeError(
            f"simulate recorded {n_rec} samples ({n_samples + 1} expected) or a "
            f"member stopped at the end point")
    if full:
        # the path: the difference at the same position along the curve;
        # the cone's error does not depend on the azimuth (a symmetric
        # reference), where the correction would only add the tremor's
        # derivative
        along = r.along if task == "path" else None
        return _twin_difference(errors, along, n_samples + 1), r.diverged.any(axis=-1)
    return errors, r.diverged


def _twin_difference(errors, along, n):
    """The twins' error difference at the same position along the
    reference (first ``n`` records; the twins on the last axis; the plain
    difference when ``along`` is None or too short).

    The twin started off the reference also drifts along it (on a curve the
    normal correction changes the speed of the closest point), and a shift
    ``da`` along a reference whose forced error varies along it adds
    ``da de/da`` to the difference: a neutral mode (the phase of the forced
    periodic motion) that neither grows nor decays and would flatten the
    envelope far below the boundary.  Subtracting it with ``de/da = (de/dk)
    / (da/dk)`` of the reference twin's record leaves the normal dynamics
    (first order in ``da``, which is of the size of ``e0``).  The record
    derivatives ``d/dk`` are central differences of order 6 in the sample
    index (7 points; order 4 and 2 towards the ends): with 3 points the
    neglected term left a periodic residual of about 2e-3 of ``e0`` on the
    sine's crests (c_tau 0.3, 4 N, two frames of latency, k_d 0.066), which
    flattened decaying envelopes there; with 7 points it is about 1e-5.
    """
    e = errors[:n]
    if along is None or e.shape[0] < 3:
        return e[..., 1] - e[..., 0]
    a = np.asarray(along, dtype=float)[:n]
    eA, aA = e[..., 0], a[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        dA = _record_derivative(eA) / _record_derivative(aA)
    dA = np.where(np.isfinite(dA), dA, 0.0)
    return (e[..., 1] - eA) - (a[..., 1] - aA) * dA


def _record_derivative(f):
    """``df/dk`` of a record along axis 0: central differences of order 6
    inside, 4 and 2 towards the ends, one-sided at the two end samples."""
    n = f.shape[0]
    out = np.empty_like(f)
    out[1:-1] = 0.5 * (f[2:] - f[:-2])
    out[0] = f[1] - f[0]
    out[-1] = f[-1] - f[-2]
    if n >= 5:
        out[2:-2] = (8.0 * (f[3:-1] - f[1:-3]) - (f[4:] - f[:-4])) / 12.0
    if n >= 7:
        out[3:-3] = (45.0 * (f[4:-2] - f[2:-4]) - 9.0 * (f[5:-1] - f[1:-5])
                     + (f[6:] - f[:-6])) / 60.0
    return out
