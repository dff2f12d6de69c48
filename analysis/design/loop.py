r"""The frozen-force loop the gain designs evaluate.

Keywords of a design, the closed loop's plant arrays (a coupled fixture's
``m x m`` loop too), the fixture loop gain per unit ``g``, the spectral
radius and the residue-weighted settling radius of the design objective
(:mod:`analysis.design`).
"""

from __future__ import annotations

import math
import numbers

import numpy as np


def _t99(rho, dt):
    """Time to 1/100 (s), :func:`analysis.gainmap.convergence_time`."""
    from ..gainmap import convergence_time

    return float(convergence_time(float(rho), float(dt)))


def _design_keywords(task, user, params, func):
    from models.params import paper_design

    from ..stability import MODEL_KEYWORDS

    for key in params:
        if key not in MODEL_KEYWORDS or key in ("k_d", "force"):
            why = (" (it is designed here)" if key == "k_d" else
                   " (give force_range / forces)" if key == "force" else "")
            raise TypeError(
                f"{func}() got an unexpected keyword argument {key!r}{why}")
    kw = paper_design(task, user)
    kw.update(params)
    return kw


def _positive(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not (0.0 < float(value) < math.inf):
        raise ValueError(f"{name}={value!r} is outside (0, inf)")
    return float(value)


def _closed(task, user, **kw):
    """The closed loop's plant arrays (a coupled fixture's ``m x m`` loop,
    :mod:`analysis.coupled`)."""
    import symbolic

    from ..coupled import closed_arrays, is_coupled

    if is_coupled(task, user):
        return closed_arrays(task, user, **kw)
    return symbolic.plant_arrays(task, user, kind="closed", **kw)


def _unit_gain(task, user, kw, forces):
    """Loop gain per unit ``g`` at each force: ``c (1 - c_tau) F s`` (1/s)."""
    import symbolic

    from ..coupled import is_coupled

    if is_coupled(task, user):  # eq. (11) linearised, the same gain per component
        return (kw["c"] * (1.0 - kw["c_tau"]) * np.asarray(forces, dtype=float)
                * kw.get("error_scale", 1.0))
    a, _ = symbolic.loop_gains(
        task, user, c=kw["c"], c_tau=kw["c_tau"], k_d=0.5,
        force=np.asarray(forces, dtype=float),
        human_gain=kw.get("human_gain", 0.0),
        error_scale=kw.get("error_scale", 1.0))
    return np.asarray(a, dtype=float)


def _rho(task, user, kw, forces, g):
    """Spectral radius at forces (F,) and gains (G,): array (G, F)."""
    g = np.asarray(g, dtype=float)
    k_d = g / (1.0 + g)
    fixed = {k: v for k, v in kw.items() if k not in ("k_d", "force")}
    A = _closed(
        task, user, k_d=k_d[:, None],
        force=np.asarray(forces, dtype=float)[None, :], **fixed).A
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


#: Settling band of the design objective (:func:`_settle_radius`): 1 %.
_SETTLE = 0.01


def _settle_radius(task, user, kw, forces, g):
    r"""Settling radius of the fixture's error at forces (F,) and gains (G,).

    The objective a designer means by "fastest convergence": how fast the
    measured error settles after a step of the fixture's reference offset
    ``r`` (the closed loop of :func:`symbolic.plant_arrays`, ``kind="closed"``:
    input ``r``, output ``e_m``).  With the eigen-decomposition ``A = V
    diag(lambda) V^{-1}`` the step response is ``e_m[k] = e_ss + sum_i c_i
    lambda_i^k``, ``c_i = -(C v_i) (V^{-1} (I - A)^{-1} B)_i``, ``e_ss = C (I
    - A)^{-1} B``, and the transient stays below its modal envelope
    ``sum_i |c_i| |lambda_i|^k``.  The settling time ``k_s`` (samples) is
    where the envelope reaches 1 % of ``|e_ss|`` (bisection; 0 when it starts
    below), and the returned radius is ``100^(-1/k_s)``: the spectral radius
    of a one-mode loop that settles as fast (equal to ``|lambda|`` for one
    mode with ``|c| = |e_ss|``), so that :func:`_t99` of it is ``k_s``
    samples.

    Each root counts by its residue ``c_i``.  A root that the fixture loop
    neither excites nor sees (uncontrollable from ``r`` or unobservable in
    ``e_m``: a factor of the characteristic polynomial that ``k_d`` does not
    move, e.g. a force filter's pole when no operator force reaches it)
    has ``c_i = 0`` and drops out exactly; the spectral radius of
    :func:`_rho` keeps it.  For the fixture's loop the residue is the root's
    sensitivity: ``A(g) = A_0 + g b c'`` with ``B`` along ``b`` and ``C``
    along ``c'``, so the impulse residue ``(C v_i)(w_i B)`` is
    ``g d lambda_i / d g`` (:math:`w_i` the left eigenvector, ``w_i v_i =
    1``) and ``c_i`` is that over ``(1 - lambda_i)``.  A root weakly coupled
    to the error (the cone's arm oscillation with a virtual mass, ``|lambda|
    = 0.99973``, ``|c_i| = 6.5e-4 |e_ss|`` at 3 kg, 50 N s/m, 1000 N/m, 0.4 N
    m) does move with ``k_d``, slowly (0.9997291 at ``k_d = 0``, 0.9997523 at
    0.9), but never reaches the 1 % band: it does not set the settling time.
    The envelope bounds the true transient from above, so ``k_s`` is an
    upper bound of the settling time; it is loose where roots nearly
    coincide (their residues grow and cancel), which makes the objective
    conservative there (the cone test checks it against simulated steps:
    within a factor 2).  Unstable loops (``rho >= 1``) and loops without a single-input
    single-output closed loop (coupled fixtures) return :func:`_rho`; so do
    loops whose step has no steady change (``e_ss = 0``).  Array (G, F)."""
    from ..coupled import is_coupled

    if is_coupled(task, user):
        return _rho(task, user, kw, forces, g)
    g = np.asarray(g, dtype=float)
    k_d = g / (1.0 + g)
    fixed = {k: v for k, v in kw.items() if k not in ("k_d", "force")}
    pa = _closed(task, user, k_d=k_d[:, None],
                 force=np.asarray(forces, dtype=float)[None, :], **fixed)
    A, B, C = pa.A, pa.B, pa.C
    if B.shape[-1] != 1 or C.shape[-2] != 1:
        return _rho(task, user, kw, forces, g)
    n = A.shape[-1]
    lam_all, V_all = np.linalg.eig(A)
    rho = np.max(np.abs(lam_all), axis=-1)        # = _rho (the same eigenvalues)
    stable = rho < 1.0
    out = rho.copy()
    if not np.any(stable):
        return out
    A, B, C = A[stable], B[stable], C[stable]
    lam, V = lam_all[stable], V_all[stable]
    xss = np.linalg.solve(np.eye(n) - A, B)                      # (P, n, 1)
    ess = (C @ xss)[:, 0, 0]
    with np.errstate(all="ignore"):
        coef = np.linalg.solve(V, -xss.astype(complex))[..., 0]  # (P, n)
        w = np.abs((C @ V)[:, 0, :] * coef) / np.abs(ess)[:, None]
    mag = np.abs(lam)
    ok = np.isfinite(w).all(axis=1) & (np.abs(ess) > 0)
    w = np.where(ok[:, None], w, 0.0)
    lg = np.log(np.maximum(mag, 1e-300))
    total = w.sum(axis=1)

    def env(k):  # log of the envelope over the band, decreasing in k
        return np.log(np.maximum((w * np.exp(k[:, None] * lg)).sum(axis=1), 1e-300)) \
            - math.log(_SETTLE)

    top = np.max(np.where(w > 0, mag, 0.0), axis=1)
    hi = np.where((total > _SETTLE) & (top > 0),
                  np.log(_SETTLE / np.maximum(total, 1e-300)) / np.log(np.maximum(top, 1e-300)),
                  0.0)
    lo = np.zeros_like(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        above = env(mid) > 0
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    ks = hi
    with np.errstate(divide="ignore"):
        r = np.where(ks > 0, np.exp(-math.log(1.0 / _SETTLE) / np.where(ks > 0, ks, 1.0)), 0.0)
    out[stable] = np.where(ok, r, rho[stable])
    return out
