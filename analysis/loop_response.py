r"""Checked margins and the root locus of a user's loop.

:func:`loop_margins` and :func:`loop_root_locus`, described in
:mod:`analysis.loops`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._common import _gain_crossovers, _q_on_circle
from .loop_sets import _as_loop, loop_gain_intervals


@dataclass(frozen=True)
class LoopMargins:
    """Checked stability margins of a user's loop at ``k = 1``.

    Attributes
    ----------
    stable : bool
        Closed loop (unit negative feedback of ``L``) asymptotically stable.
    spectral_radius : float
        Of the closed-loop matrix.
    gain_margin : float or None
        Upper gain factor to instability (``hi`` of the stable piece of
        :func:`loop_gain_intervals` containing 1; inf if none).  Every phase
        crossover counts, ``z = -1`` included.
    lower_gain_margin : float or None
        Lower factor (< 1) at which decreasing the gain destabilises the loop,
        None if no positive one.
    phase_crossover_frequency : float
        Frequency of the ``gain_margin`` crossing (rad/s; nan if none).
    phase_margin_deg : float or None
        Smallest ``|180 + angle L|`` over every gain crossover (deg); inf
        without a crossover.
    crossover_frequency : float
        Its gain-crossover frequency (rad/s).
    crossover_frequencies : tuple of float
        Every gain crossover ``|L(e^{jw T})| = 1`` in ``[0, pi/T]`` (rad/s).
    delay_margin_s : float or None
        Smallest extra continuous loop delay that puts a root on the unit
        circle (s); inf without a crossover.
    dt : float
        Sampling time (s).
    checks : dict
        Independent residuals: ``gain_margin_rho_minus_1`` (spectral radius
        - 1 at the gain margin, eigenvalues), ``phase_margin_eig_distance``
        (distance of the nearest closed-loop eigenvalue of the loop rotated
        by the phase margin from ``e^{jw_c T}``), ``crossover_magnitude_error``.
    control : dict
        python-control's :func:`control.stability_margins` figures ``gm``,
        ``pm``, ``wpc``, ``wgc`` and, for each, whether it agrees with the
        checked figure to 1e-6 relative (``gm_agrees``, ``pm_agrees``).  A
        figure that disagrees is python-control's, not vfstab's.
    certified : bool
        False when the stable set the gain margins come from is not
        certified (:func:`analysis.loops.loop_gain_intervals`: a radius not
        resolved in double precision); ``note`` then says why.
    note : str
    """

    stable: bool
    spectral_radius: float
    gain_margin: float | None
    lower_gain_margin: float | None
    phase_crossover_frequency: float
    phase_margin_deg: float | None
    crossover_frequency: float
    crossover_frequencies: tuple
    delay_margin_s: float | None
    dt: float
    checks: dict = field(default_factory=dict, compare=False)
    control: dict = field(default_factory=dict, compare=False)
    certified: bool = True
    note: str = ""

    def to_dict(self):
        """JSON-ready dict; inf and nan become None."""
        from .margins import _json_ready

        return _json_ready({k: getattr(self, k) for k in self.__dataclass_fields__})


def _strictly_proper_shift(loop):
    """``(A2, u2, v2)`` with ``v2'(zI - A2)^{-1} u2 = z^{-1} L(z)``.

    The extra state holds the delayed input: ``x+ = A x + B w``, ``w+ = e``,
    ``y = C x + D w``.  On the unit circle ``|z^{-1} L| = |L|``.
    """
    n = loop.A.shape[0]
    A2 = np.zeros((n + 1, n + 1))
    A2[:n, :n] = loop.A
    A2[:n, n] = loop.B
    u2 = np.zeros(n + 1)
    u2[n] = 1.0
    v2 = np.concatenate([loop.C, [loop.D]])
    return A2, u2, v2


def _response(loop, w):
    """``L(e^{jw})`` at normalised frequencies ``w`` (rad/sample)."""
    A2, u2, v2 = _strictly_proper_shift(loop)
    w = np.atleast_1d(np.asarray(w, dtype=float))
    K = w.size
    q, _ = _q_on_circle(np.broadcast_to(A2, (K,) + A2.shape),
                        np.broadcast_to(u2, (K, u2.size)),
                        np.broadcast_to(v2, (K, v2.size)), w)
    return q * np.exp(1j * w)


def _control_check(L, gm, pm):
    """python-control's figures beside the checked ones, flagged."""
    import control

    out = {}
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        with np.errstate(all="ignore"):
            try:
                cgm, cpm, _, cwpc, cwgc, _ = control.stability_margins(L)
            except Exception as exc:  # a cross-check only
                out["error"] = f"{type(exc).__name__}: {exc}"
                return out

    def agrees(a, b):
        if a is None or b is None:
            return False
        if math.isinf(a) or math.isinf(b):
            return a == b
        return abs(a - b) <= 1e-6 * max(1.0, abs(b))

    out.update(gm=float(cgm), pm=float(cpm), wpc=float(cwpc), wgc=float(cwgc),
               gm_agrees=agrees(float(cgm), gm), pm_agrees=agrees(float(cpm), pm),
               warnings=sorted({f"{w.category.__name__}: {w.message}" for w in rec}))
    return out


def _tangent_crossovers(A2, u2, v2):
    """Every gain crossover ``|L(e^{jw})| = 1`` in ``[0, pi]``: those of
    :func:`analysis._common._gain_crossovers` (pencil, Newton-polished), and
    the pencil's own angles where ``| |L| - 1 |`` is below 1e-6 but Newton
    left them: two crossovers within 1e-8 rad of each other (a sharp
    resonance, audit2) make a nearly double root, the clipped Newton steps
    leave its basin, and the phase margin read inf.  An extra candidate can
    only lower the phase and delay margins (``|L|`` is 1 there to 1e-6; the
    check ``crossover_magnitude_error`` reports the largest residual)."""
    from ._common import _RADIUS_TOL, _magnitude_pencil_eigvals

    wc = _gain_crossovers(A2, u2, v2, 1.0)
    z = _magnitude_pencil_eigvals(A2[None], u2[None], v2[None], 1.0)[0]
    near = np.isfinite(z) & (np.abs(np.abs(z) - 1.0) < _RADIUS_TOL) & (z.imag >= -1e-12)
    w = np.clip(np.angle(z[near]), 0.0, np.pi)
    if w.size:
        K = w.size
        q, _ = _q_on_circle(np.broadcast_to(A2, (K,) + A2.shape), np.broadcast_to(u2, (K, u2.size)),
                            np.broadcast_to(v2, (K, v2.size)), w)
        w = w[np.isfinite(q) & (np.abs(np.abs(q) - 1.0) < 1e-6)]
        w = np.array([x for x in w if not np.any(np.abs(wc - x) <= 1e-6)])
        if w.size:
            wc = np.unique(np.concatenate([wc, w]))
    return wc


def loop_margins(L):
    """Gain, phase and delay margins of a user's loop, eigenvalue-checked.

    The gain margins come from the exact stable set
    (:func:`loop_gain_intervals`, every phase crossover including
    ``z = -1``), the phase margin from every gain crossover of the
    magnitude pencil (polished by Newton's method), and each figure is
    checked by eigenvalues; python-control's own figures are reported beside
    them with a flag where they disagree (:attr:`LoopMargins.control`).

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        Discrete-time SISO loop (``dt > 0``), closed by unit negative
        feedback.

    Returns
    -------
    LoopMargins
        Margin fields are None when the closed loop is unstable (margins are a
        distance to instability).

    Raises
    ------
    TypeError, ValueError
        As for :func:`loop_gain_intervals`.

    Examples
    --------
    ``L = a/(z - 1)`` (an integrator, ``a = 0.5``) closes to ``z = 1 - a``: gain
    margin ``2/a = 4`` (through ``z = -1``), phase margin
    ``90 - asin(a/2)`` deg = 75.5225 deg.

    >>> import control
    >>> m = loop_margins(control.tf([0.5], [1.0, -1.0], 0.01))
    >>> round(m.gain_margin, 9), round(m.phase_margin_deg, 4)
    (4.0, 75.5225)
    >>> m.control["gm_agrees"]          # python-control 0.10.2: gm = inf
    False
    """
    loop = _as_loop(L)
    sset = loop_gain_intervals(L)
    rho = float(loop.rho(1.0)[0])
    stable = rho < 1.0
    piece = next(((a, b) for a, b in sset.intervals if a < 1.0 < b), None)
    dt = loop.dt
    proof = dict(certified=bool(sset.certified),
                 note="" if sset.certified else "NOT certified: the gain margins come from "
                 f"a stable set that is not certified ({sset.note})")
    if not stable or piece is None:
        return LoopMargins(stable=False, spectral_radius=rho, gain_margin=None,
                           lower_gain_margin=None, phase_crossover_frequency=math.nan,
                           phase_margin_deg=None, crossover_frequency=math.nan,
                           crossover_frequencies=(), delay_margin_s=None, dt=dt,
                           control=_control_check(L, None, None), **proof)
    if proof["certified"] and sset.proved_piece(1.0) is None:
        # gain 1 within the set's tolerance of an open end of its piece
        proof = dict(certified=False,
                     note=f"NOT certified: the gain 1 lies within the stable set's tolerance "
                          f"{sset.tolerance:g} of an end of its piece {piece}: stability "
                          f"not proved")
    lo, hi = piece
    gm = hi
    lgm = lo if lo > 0 else None
    checks = {}
    wpc = next((c.frequency for c in sset.crossings if c.value == hi), math.nan)
    if math.isfinite(gm):
        checks["gain_margin_rho_minus_1"] = float(loop.rho(gm)[0]) - 1.0
    if lgm is not None:
        checks["lower_gain_margin_rho_minus_1"] = float(loop.rho(lgm)[0]) - 1.0
    # gain crossovers |L| = 1 (magnitude pencil of z^{-1} L, same modulus)
    A2, u2, v2 = _strictly_proper_shift(loop)
    wc = _tangent_crossovers(A2, u2, v2) if np.any(v2) else np.zeros(0)
    if wc.size:
        Lc = _response(loop, wc)
        checks["crossover_magnitude_error"] = float(np.max(np.abs(np.abs(Lc) - 1.0)))
        pm_all = np.degrees(np.angle(-Lc))
        i = int(np.argmin(np.abs(pm_all)))
        pm, w_c = float(pm_all[i]), float(wc[i])
        with np.errstate(divide="ignore"):
            lag = np.mod(np.radians(pm_all), 2 * np.pi)
            dm = float(np.min(np.where(wc > 0, lag / (wc / dt), math.inf)))
        # check: the loop rotated by -PM has a closed-loop root at e^{jw_c}
        rot = np.exp(-1j * np.radians(pm))
        with np.errstate(divide="ignore", invalid="ignore"):
            gam = -rot / (1.0 + rot * loop.D)
        lam = np.linalg.eigvals(loop.A + gam * np.outer(loop.B, loop.C))
        checks["phase_margin_eig_distance"] = float(np.min(np.abs(lam - np.exp(1j * w_c))))
        w_c = w_c / dt
    else:
        pm, w_c, dm = math.inf, math.nan, math.inf
    return LoopMargins(stable=True, spectral_radius=rho, gain_margin=gm,
                       lower_gain_margin=lgm, phase_crossover_frequency=wpc,
                       phase_margin_deg=pm, crossover_frequency=w_c,
                       crossover_frequencies=tuple(float(x) / dt for x in wc),
                       delay_margin_s=dm, dt=dt, checks=checks,
                       control=_control_check(L, gm, pm), **proof)


@dataclass(frozen=True)
class LoopRootLocus:
    """Closed-loop poles of ``k L`` along a gain grid.

    Attributes
    ----------
    gains : ndarray (m,)
        The grid of ``k``, sorted.
    poles : ndarray (m, n) complex
        Closed-loop poles (z-plane), columns continuous along the grid.
    stable : ndarray (m,) bool
        Spectral radius < 1 at each gain.
    crossings : tuple of Crossing
        The exact unit-circle crossings in the grid's range
        (:func:`loop_gain_intervals`).
    dt : float
        Sampling time (s).
    """

    gains: np.ndarray
    poles: np.ndarray
    stable: np.ndarray
    crossings: tuple
    dt: float


def loop_root_locus(L, gains=None, *, n=400):
    """Closed-loop poles of the unit negative feedback of ``k L``.

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        Discrete-time SISO loop.
    gains : array_like, optional
        Gains ``k``; default ``n`` points on ``[0, 2 k_max]`` with ``k_max``
        the largest finite crossing (or ``[0, 10]``), plus every crossing.
    n : int, optional
        Grid size of the default grid, 2 to 100 000.

    Returns
    -------
    LoopRootLocus

    Examples
    --------
    >>> import control
    >>> rl = loop_root_locus(control.tf([0.5], [1.0, -1.0, 0.0], 1.0), n=50)
    >>> round(rl.crossings[-1].value, 12), bool(rl.stable[1]), bool(rl.stable[-1])
    (2.0, True, False)
    """
    loop = _as_loop(L)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= n <= 100_000:
        raise ValueError(f"n must be an integer in [2, 100000], got {n!r}")
    if gains is None:
        sset = loop_gain_intervals(L)
        finite = [c.value for c in sset.crossings if math.isfinite(c.value)]
        top = 2.0 * max(finite) if finite else 10.0
        k = np.unique(np.concatenate([np.linspace(0.0, top, n), finite]))
    else:
        k = np.sort(np.asarray(gains, dtype=float).ravel())
        if k.size == 0 or not np.all(np.isfinite(k)) or k.size > 100_000:
            raise ValueError(
                f"gains must be 1 to 100000 finite numbers, got {k.size} values")
        lo, hi = float(k[0]), float(k[-1])
        sset = loop_gain_intervals(L, bounds=(lo - 1e-12 * max(1.0, abs(lo)),
                                              hi + 1e-12 * max(1.0, abs(hi))))
    ok = 1.0 + k * loop.D != 0.0
    k = k[ok]
    P = np.linalg.eigvals(loop.closed(k)) if loop.A.shape[0] else np.zeros((k.size, 0))
    # continuous columns: match each row to the previous by nearest neighbour
    from scipy.optimize import linear_sum_assignment

    for i in range(1, P.shape[0]):
        cost = np.abs(P[i][None, :] - P[i - 1][:, None])
        _, col = linear_sum_assignment(cost)
        P[i] = P[i][col]
    stable = np.max(np.abs(P), axis=1) < 1.0 if P.shape[1] else np.ones(k.size, bool)
    return LoopRootLocus(gains=k, poles=P, stable=stable, crossings=sset.crossings,
                         dt=loop.dt)
