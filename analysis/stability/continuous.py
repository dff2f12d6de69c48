"""Stable sets in a continuous parameter.

The D-decomposition where the loop is affine and of rank one in the
parameter, the certified Rouche scan where a closed form exists
(:mod:`analysis._paramscan`), otherwise an eigenvalue grid with
:func:`scipy.optimize.brentq` (not certified); methods and ends as in
:mod:`analysis.stability`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .._common import (_STRUCTURE_RTOL, _affine_rank_one, _circle_crossings, _first_few,
                       _g_from_kd, _kd_from_g, _pieces_with_proofs, _runs)
from .keywords import _CONTINUOUS, _TOL, _plant, _rho_function
from .results import Crossing, StabilityWarning, StableSet

__all__ = []


def _identity(x):
    return np.asarray(x, dtype=float)


def _gain_map(param, nominal):
    """Affine gain variable of a parameter: ``(to_gain, from_gain, samples)``.

    ``samples`` are four admissible parameter values (the first is the
    reference of the affine model) at which the structure is checked.
    """
    if param == "k_d":
        return _g_from_kd, _kd_from_g, np.array([0.0, 0.5, 0.2, 0.75])
    if param == "c_tau":
        return _identity, _identity, np.array([0.0, 1.0, 0.25, 0.75])
    # the structure is checked far from the nominal value too: a weak
    # nonlinearity at the nominal value (the cone's kappa(0) = sin(a)/a at
    # a = c F T = 0.003) passes a check on nearby samples only
    if param == "human_gain":
        s = nominal if nominal > 0 else 1.0
        return _identity, _identity, np.array([0.0, s, 0.25 * s, 3.0 * s, 41.0 * s,
                                               997.0 * s])
    s = nominal  # force, error_scale, c: open at 0
    return _identity, _identity, np.array([s, 2.0 * s, 0.5 * s, 3.0 * s, 37.0 * s,
                                           1013.0 * s])


def _rel(param, b):
    """Scale of the tolerance at boundary ``b``."""
    return 1.0 if param == "k_d" else max(1.0, abs(b))


def _brentq_boundary(rho_at, b, gap_lo, gap_hi, scale):
    """Root of ``rho - 1`` in a small bracket around ``b`` (nan if none)."""
    from scipy.optimize import brentq

    delta = min(1e-6 * scale, 0.45 * gap_lo, 0.45 * gap_hi)
    if not delta > 0:
        return math.nan

    def f(x):
        return float(rho_at(np.array([x]))[0]) - 1.0

    x0, x1 = b - delta, b + delta
    if not f(x0) * f(x1) < 0:
        return math.nan
    return brentq(f, x0, x1, xtol=1e-15 * max(1.0, abs(b)),
                  rtol=4 * np.finfo(float).eps, maxiter=200)


def _verdict_function(task, user, design, param, rho_at):
    """``verdict_at(values) -> (rho, proved)``: the gain maps' design-point
    verdict (:func:`analysis.gainmap._design_point`) at each value of
    ``param``, the others at ``design``: the one-cell certificate of the
    closed form (a certified radius farther than ``1e-9 max(1, rho)`` from
    1), else the map's route on the cell (a certified radius, a certified
    zero count, the exact root at ``z = 1``, or the power/Stein certificate
    of the matrix, :mod:`analysis.matrix_verdict`).  One cell a test point.
    Where the verdict raises or overflows, ``rho_at``'s radius, not proved."""
    from ..gainmap import _design_point
    from ..spectral import _resolve

    def one(x):
        try:
            with np.errstate(all="ignore"):  # e.g. c = 1e40: the closed form overflows
                rho, ok = _design_point(task, user, "auto",
                                        _resolve(task, user, {**design, param: x}))
        except (ValueError, ArithmeticError):  # nothing proved: the radius as computed
            return float(rho_at(np.array([x]))[0]), False
        rho = float(rho)
        if not math.isfinite(rho):
            return float(rho_at(np.array([x]))[0]), False
        return rho, bool(ok)

    def verdict_at(values):
        got = [one(float(x)) for x in np.atleast_1d(np.asarray(values, dtype=float))]
        return (np.array([r for r, _ in got], dtype=float),
                np.array([p for _, p in got], dtype=bool))

    return verdict_at


def _moving_frame(task, user):
    """True when the loop has the per-tick factors of a moving error frame
    (the cone; a fixture whose reference moves, e.g. a circle)."""
    if isinstance(task, str) and task in ("rcm", "path"):
        return task == "rcm"
    from symbolic.plants import _moving_frame as moving

    return moving(task, user)


def _d_decomposition(task, user, design, param, nominal, bounds, rho_at):
    """D-decomposition in ``param``; None if not affine and rank one."""
    if param in ("force", "c") and _moving_frame(task, user):
        # alpha = c F T sets the rotation factors kappa (DERIVATION.md
        # section 6; a fixture's moving reference, e.g. a circle's c F T / R):
        # never affine, however weakly curved at the nominal
        return None
    to_gain, from_gain, samples = _gain_map(param, nominal)
    pa = _plant(task, user, design, **{param: samples})
    gains = to_gain(samples)
    A0, u, v, aerr, rerr = _affine_rank_one(pa.A[None], gains)
    if not (aerr[0] < _STRUCTURE_RTOL and rerr[0] < _STRUCTURE_RTOL):
        return None
    lo, hi = bounds
    scale = 1.0 if param == "k_d" else max(abs(nominal), 1.0)
    cross = []
    if np.any(u):  # else the parameter does not enter the loop
        _, w, gam, z = _circle_crossings(A0, u, v)
        vals = from_gain(gains[0] + gam)
        # a crossing at the range end is the end itself; only the rounding of
        # gains[0] + gam (0 for k_d, whose reference gain is 0) is snapped,
        # never a small crossing of a large loop gain (k_d* ~ 5e-13 at 1e12 N)
        eps64 = 64 * np.finfo(float).eps
        snap_lo = eps64 * max(abs(float(gains[0])), abs(lo))
        snap_hi = eps64 * max(abs(float(gains[0])), abs(hi)) if math.isfinite(hi) else 0.0
        cross = [(float(x), float(wi), complex(zi))
                 for x, wi, zi in zip(vals, w, z)
                 if np.isfinite(x) and lo + snap_lo < x
                 and (x < hi - snap_hi if math.isfinite(hi) else True)]
    breaks = [c[0] for c in cross]
    # each piece's test point by a proved verdict, not rho < 1 as computed
    # (audit11: a short piece's test point within rounding of rho = 1)
    verdict_at = _verdict_function(task, user, design, param, rho_at)
    pieces, unproved = _pieces_with_proofs(breaks, lo, hi, rho_at, verdict_at,
                                           scale=scale)
    # locate every finite boundary independently (brentq on rho - 1)
    pts = np.unique(np.array([lo, hi] + breaks, dtype=float))
    diffs = []
    for piece in pieces:
        for b in piece:
            if b in (lo, hi):
                continue
            j = int(np.searchsorted(pts, b))
            gap_lo = b - pts[j - 1] if j > 0 else math.inf
            gap_hi = pts[j + 1] - b if j + 1 < pts.size else math.inf
            r = _brentq_boundary(rho_at, b, gap_lo, gap_hi, scale)
            if math.isfinite(r):
                diffs.append(abs(r - b) / _rel(param, b))
    ends = {b for p in pieces for b in p}
    crossings = tuple(
        Crossing(value=x, frequency=w / pa.dt, z=z, boundary=x in ends)
        for x, w, z in sorted(cross))
    confirm = max(diffs) if diffs else math.nan
    closed, unproved_ends = _closed_ends(param, pieces, bounds, rho_at, verdict_at)
    return pieces, crossings, confirm, pa.dt, closed, unproved + unproved_ends


def _admissible(param, x):
    """True when the model accepts ``param = x`` (a range end may be open)."""
    if not math.isfinite(x):
        return False
    if x == 0.0 and param in ("force", "c", "error_scale"):
        return False
    return not (param == "k_d" and x >= 1.0)


def _closed_ends(param, pieces, searched, rho_at, verdict_at=None):
    """Per piece ``(lo closed, hi closed)``: only an admissible, stable end
    of the searched range belongs to its piece (an interior end is a
    unit-circle crossing, spectral radius 1).

    With ``verdict_at`` (:func:`_verdict_function`) an end is closed only
    where its verdict is proved stable, and ``(closed, unproved)`` is
    returned, ``unproved`` the ``(value, rho)`` of ends computed stable but
    not proved."""
    lo_s, hi_s = searched
    out, unproved = [], []
    for a, b in pieces:
        ends = []
        for x, at in ((a, lo_s), (b, hi_s)):
            if not (x == at and _admissible(param, x)):
                ends.append(False)
            elif verdict_at is None:
                ends.append(bool(float(rho_at(np.array([x]))[0]) < 1.0))
            else:
                rho, ok = verdict_at(np.array([x]))
                ends.append(bool(rho[0] < 1.0 and ok[0]))
                if rho[0] < 1.0 and not ok[0]:
                    unproved.append((float(x), float(rho[0])))
        out.append(tuple(ends))
    return tuple(out) if verdict_at is None else (tuple(out), unproved)


def _spot_check(param, pieces, rho_at):
    """Defence in depth for the D-decomposition: the spectral radius at seven
    interior points of every piece (a crossing the pencil missed would leave
    an unstable stretch inside a piece).  Returns ``(value, rho)`` of the
    first failure, or None."""
    t = np.array([0.02, 0.1, 0.25, 0.5, 0.75, 0.9, 0.98])
    pts = []
    for a, b in pieces:
        if math.isinf(b):
            base = max(abs(a), 1.0)
            pts.append(a + base * np.array([0.1, 1.0, 10.0, 1e3, 1e6]))
        elif b > a:
            pts.append(a + (b - a) * t)
    if not pts:
        return None
    x = np.concatenate(pts)
    x = x[[_admissible(param, v) for v in x]]
    if x.size == 0:
        return None
    rho = np.asarray(rho_at(x))
    bad = np.nonzero(rho > 1.0 + 1e-12)[0]  # clearly unstable, not rounding
    return None if bad.size == 0 else (float(x[bad[0]]), float(rho[bad[0]]))


def _default_search_hi(lo, nominal):
    """Upper end of the searched range of the grid fallback on ``(lo, inf)``."""
    return lo + 100.0 * max(abs(nominal), 1e-300)


def _grid_brentq(task, user, design, param, nominal, searched, rho_at, grid_size):
    """Fallback: uniform eigenvalue grid on the finite ``searched`` range,
    brentq at sign changes, eigenvalue confirmation (not certified)."""
    from scipy.optimize import brentq

    lo, hi = searched
    x = np.linspace(lo, hi, grid_size)
    if not _admissible(param, x[0]):
        x[0] = lo + 0.5 * (x[1] - x[0])
    if not _admissible(param, x[-1]):
        x[-1] = hi - 0.5 * (x[-1] - x[-2])
    rho = np.concatenate([rho_at(x[i:i + 256]) for i in range(0, x.size, 256)])
    stable = rho < 1.0

    def f(s):
        return float(rho_at(np.array([s]))[0]) - 1.0

    def root(a, b):
        return float(brentq(f, a, b, xtol=1e-15 * max(1.0, abs(b)),
                            rtol=4 * np.finfo(float).eps, maxiter=200))

    pieces = []
    for i, j in _runs(stable):
        a = lo if i == 0 else root(x[i - 1], x[i])
        b = hi if j == x.size - 1 else root(x[j], x[j + 1])
        pieces.append((float(a), float(b)))
    crossings = []
    dt = _plant(task, user, design, **{param: x[:1]}).dt
    for e in sorted({e for p in pieces for e in p if e not in (lo, hi)}):
        lam = np.linalg.eigvals(_plant(task, user, design, **{param: np.array([e])}).A[0])
        zc = lam[np.argmax(np.abs(lam))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=e, frequency=abs(np.angle(zc)) / dt, z=zc,
                                  boundary=True))
    resolution = float(x[1] - x[0]) if x.size > 1 else math.nan
    return pieces, tuple(crossings), dt, resolution


def _certified(task, user, design, param, bounds, rho_at, fam):
    """The certified scan of :mod:`analysis._paramscan` on ``bounds``.

    Returns ``(pieces, crossings, searched, period, tolerance, confirm,
    dt)``.  With a period and an unbounded (or more than 64 periods long)
    range, the pieces of one period ``(lo, lo + period)``.
    """
    from .. import _paramscan

    lo, hi = bounds
    period = fam.period
    if period is not None and (math.isinf(hi) or hi - lo > 64 * period):
        searched = (lo, lo + period)
    elif math.isinf(hi):
        # not periodic (the operator's term decays like 1/x): four periods
        # of the rotation, and nothing is claimed above
        searched = (lo, lo + 4 * 2 * np.pi / fam.gamma)
    else:
        searched = (lo, hi)
    pieces, width, clusters = _paramscan._certified_scan(fam, searched[0], searched[1],
                                                         rho_at, _TOL)
    # ends within one boundary cluster of the range ends are the range ends
    out = []
    for a, b in pieces:
        for c0, c1 in clusters:
            if c0 == searched[0] and a == c1:
                a = searched[0]
            if c1 == searched[1] and b == c0:
                b = searched[1]
        out.append((a, b))
    # independent check: brentq on rho - 1 next to every interior end
    diffs = []
    for a, b in out:
        for e in (a, b):
            if e in searched:
                continue
            sc = max(1.0, abs(e))
            r = _brentq_boundary(rho_at, e, 4 * _TOL * sc, 4 * _TOL * sc, sc)
            if math.isfinite(r):
                diffs.append(abs(r - e) / sc)
    dt = _plant(task, user, design, **{param: np.array([0.5 * (searched[0] + searched[1])])}).dt
    crossings = []
    for e in sorted({e for p in out for e in p if e not in searched}):
        lam = np.linalg.eigvals(_plant(task, user, design, **{param: np.array([e])}).A[0])
        zc = lam[np.argmin(np.abs(np.abs(lam) - 1.0))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=e, frequency=abs(np.angle(zc)) / dt, z=zc,
                                  boundary=True))
    tolerance = max(_TOL, width)
    confirm = max(diffs) if diffs else math.nan
    return out, tuple(crossings), searched, period, tolerance, confirm, dt


def _check_bounds(param, bounds):
    lo_ok, hi_ok = _CONTINUOUS[param]
    if bounds is None:
        return (lo_ok, hi_ok)
    try:
        lo, hi = float(bounds[0]), float(bounds[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"bounds={bounds!r} must be a pair (lo, hi)") from exc
    if not lo_ok <= lo < hi <= hi_ok:
        raise ValueError(f"bounds={bounds!r} for {param} must satisfy "
                         f"{lo_ok:g} <= lo < hi <= {hi_ok:g}")
    return (lo, hi)


def _continuous(param, task, user, design, nominal, bounds, grid_size, stacklevel):
    from ..coupled import coupled_kd_intervals, is_coupled

    coupled = is_coupled(task, user)
    if coupled and param == "k_d":  # the m x m loop g L_1 (analysis.coupled)
        return coupled_kd_intervals(task, user, design, bounds)
    rho_at = _rho_function(task, user, design, param)
    meta = dict(task=task, user=user, **design)
    res = None if coupled else _d_decomposition(task, user, design, param, nominal,
                                                bounds, rho_at)
    if res is not None:
        pieces, crossings, confirm, dt, closed, unproved = res
        if math.isfinite(confirm) and confirm > _TOL:
            warnings.warn(
                f"{param}: a D-decomposition boundary and the brentq root of "
                f"spectral radius - 1 differ by {confirm:.3g} (tolerance "
                f"{_TOL:g})", StabilityWarning, stacklevel=stacklevel + 1)
        missed = _spot_check(param, pieces, rho_at)
        note = ("exact: every unit-circle crossing in the range (D-decomposition), "
                "each piece's test point proved (a certified radius, root count or "
                "matrix certificate) and confirmed by eigenvalues")
        if unproved:
            # a test point within rounding of rho = 1 (audit11): its side is
            # the one computed, not proved
            shown = _first_few(unproved, lambda t: f"{param} = {t[0]:.17g} (rho {t[1]:.17g})")
            note = (f"NOT certified: the verdict at the test point {shown} is not "
                    f"proved (no certified radius farther than 1e-9 max(1, rho) from 1, "
                    f"no certified root count, no matrix certificate: e.g. a radius "
                    f"within rounding of 1); the pieces there are taken from the "
                    f"radius as computed")
            warnings.warn(f"{param}: {note}", StabilityWarning, stacklevel=stacklevel + 1)
        if missed is not None:
            miss = (f"NOT certified: the spectral radius is {missed[1]:.6g} at "
                    f"{param} = {missed[0]:.10g} inside a piece (a crossing the "
                    f"pencil missed)")
            note = f"{miss}; {note}" if unproved else miss
            warnings.warn(f"{param}: {miss}", StabilityWarning, stacklevel=stacklevel + 1)
        return StableSet(parameter=param, intervals=tuple(pieces),
                         method="d-decomposition", tolerance=_TOL,
                         crossings=crossings, bounds=bounds, dt=dt, design=meta,
                         confirm_max_diff=confirm, closed=closed,
                         certified=missed is None and not unproved, note=note)
    why_grid = ""
    if coupled:  # certified where the m x m loop is affine in param (analysis.coupled)
        from ..coupled import coupled_param_intervals

        got, why_grid = coupled_param_intervals(task, user, design, param, bounds, nominal)
        if got is not None:
            return got
    from .. import _paramscan

    fam = None if coupled else _paramscan._closed_form(task, user, design, param)
    if fam is not None:
        lo, hi = bounds
        x_chk = np.array([0.37, 0.71, 1.13]) * (nominal if nominal > 0 else 1.0)
        misfit = _paramscan._check_family(fam, task, user, design, param, x_chk)
        if not misfit < 1e-9:
            fam = None
            warnings.warn(
                f"{param}: the closed form of the rotation factor disagrees with the "
                f"plant (relative {misfit:.3g}); using the uncertified grid",
                StabilityWarning, stacklevel=stacklevel + 1)
    if fam is not None:
        try:
            cert = _certified(task, user, design, param, bounds, rho_at, fam)
        except _paramscan._ScanTooLong as exc:
            cert = None
            warnings.warn(f"{param}: {exc}; using the uncertified grid",
                          StabilityWarning, stacklevel=stacklevel + 1)
    if fam is not None and cert is not None:
        pieces, crossings, searched, period, tol, confirm, dt = cert
        if period is not None:
            note = (f"certified (Rouche on the closed-form characteristic polynomial); "
                    f"the loop is periodic in {param} with period {period:.10g}: "
                    f"pieces of one period")
        elif searched != tuple(bounds):
            note = (f"certified on the searched range {searched[0]:g} to "
                    f"{searched[1]:.10g}; nothing is claimed above it")
        else:
            note = "certified (Rouche on the closed-form characteristic polynomial)"
        # a closed range end by a proved verdict too (audit11); one not proved
        # stays open (a point left out, not a stable claim) and is named
        closed, open_ends = _closed_ends(param, pieces, searched, rho_at,
                                         _verdict_function(task, user, design, param,
                                                           rho_at))
        if open_ends:
            note += "; " + ", ".join(f"{param} = {x:.17g} (rho {r:.17g})"
                                     for x, r in open_ends) + (
                " left open: its verdict is not proved")
        return StableSet(parameter=param, intervals=tuple(pieces), method="rouche",
                         tolerance=tol, crossings=crossings, bounds=bounds, dt=dt,
                         design=meta, confirm_max_diff=confirm, closed=closed,
                         certified=True,
                         searched=None if searched == tuple(bounds) else searched,
                         period=period, note=note, rounding="bounded")
    lo, hi = bounds
    searched = (lo, hi if math.isfinite(hi) else _default_search_hi(lo, nominal))
    warnings.warn(
        f"the closed loop is not affine and rank one in {param} ({task}/{user}) and "
        f"has no closed form here: falling back to an uncertified eigenvalue grid "
        f"of {grid_size} points on {searched[0]:g} to {searched[1]:.6g}; stable "
        f"pieces narrower than the grid spacing, and unstable gaps as narrow, "
        f"can be missed",
        StabilityWarning, stacklevel=stacklevel + 1)
    pieces, crossings, dt, resolution = _grid_brentq(task, user, design, param, nominal,
                                                     searched, rho_at, grid_size)
    note = (f"NOT certified: eigenvalue grid of {grid_size} points, spacing "
            f"{resolution:.3g}; pieces and gaps narrower than that can be missed")
    if why_grid:
        note += f"; no certified route for this coupled fixture: {why_grid}"
    if searched != tuple(bounds):
        note += f"; searched {searched[0]:g} to {searched[1]:.6g}, nothing is claimed above"
    return StableSet(parameter=param, intervals=tuple(pieces), method="grid+brentq",
                     tolerance=_TOL, crossings=crossings, bounds=bounds, dt=dt,
                     design=meta, grid_size=grid_size,
                     closed=_closed_ends(param, pieces, searched, rho_at),
                     certified=False,
                     searched=None if searched == tuple(bounds) else searched,
                     resolution=resolution, note=note)
