r"""Certified spectral radius of one closed-form polynomial (a map's design point).

A gain map reports its design point's spectral radius and whether its
verdict is proved (:attr:`analysis.gainmap.GainMap.paper_point_spectral_radius`,
``paper_point_proved``).  Through the map's own batched route one cell costs
0.6-1.7 ms (the routes' stages are vectorised over cells: column statistics,
a two-node table, the dominant-chunk stages and their counts are each a few
dozen numpy calls, whatever the number of cells).  :func:`point_radius`
certifies one polynomial with scalar arithmetic instead, on the same
certificates:

* **core degree <= 16** (the perfect users' loops, degree 2-3): every root
  from the companion eigenvalues (closed forms up to degree 3), polished by
  Newton's method; the Newton inclusion disc about each iterate ``z``,

  .. math:: |w - z| \le n \frac{|p(z)| + \gamma S(|z|)}{|p'(z)| - \gamma S'(|z|)}
            (1 + 16 u),

  holds a root of every polynomial of the coefficients' box (``p'/p =
  sum_i 1/(z - r_i)``; ``S = sum_j |c_j| x^{e_j}``, ``gamma = 10 (n + 1)
  eps`` plus the coefficients' own relative error bound: the rounding
  allowance of :func:`analysis.polystab._certified_radius` and
  :func:`analysis.polycluster._direct_discs`); when the ``n`` discs are
  pairwise disjoint each holds exactly one root, so ``rho`` lies within the
  largest radius of ``max_i |z_i|``;
* **above** (the human users' 47-state delay lines): warm starts from the
  roots of the top part (the terms of degree ``>= n - 8``; for a delay line
  ``z^e T + B`` they approximate the roots outside the delay ring), then from
  every companion root (:func:`analysis.polyaberth._scaled_roots`); Newton on
  each; the discs of the outermost iterates (pairwise disjoint, each a pair
  with its mirror image when ``Im z > e``) and **one count** of the zeros in
  ``|w| < R`` below them: by Rouche's theorem against the top part of a
  delay line ``z^e T + B`` (:func:`_rouche_top`, scalar), else by the
  argument principle over the box of ``p(R w)``
  (:func:`analysis.polystab._circle_count`, the box of
  :func:`analysis.polycluster._count_inside`): ``n - q`` zeros inside proves
  exactly ``q`` roots outside, one in each disc (the cluster certificate of
  :mod:`analysis.polycluster`, for one cell).  A start on a root that is not
  the dominant one cannot give a wrong radius: the count then finds more
  roots outside than discs, and the next radius or start is tried.

A radius is accepted when every disc it rests on has ``2 e <= 1e-9 max(1,
rho)`` (the other routes' tolerance), and its verdict ``rho < 1`` is taken
as proved only where ``|rho - 1|`` exceeds that tolerance (as
:func:`analysis.polyradius._verdicts`).  Everything else (no closed form, a
coefficient bound above ``analysis.spectral._COEF_REL_MAX``, discs that do
not separate, a count that disagrees, a radius within the tolerance of 1
whose verdict needs a count or the exact unit root) returns ``None``: the
caller then takes the map's own route (:func:`analysis.spectral._spectral_radius`).
Nothing is remembered between calls.

Measured (min of 200 calls, CPU, the README main job's four design points):
see ``analysis.gainmap._design_point``.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from .polystab import _RHO_TOL, _U

__all__ = ["point_radius", "point_verdict"]

#: Highest core degree certified by every root's disc (above: the outermost
#: roots' discs and one count).
_ALL_ROOTS_MAX_DEGREE = 16

#: Degree of the top part whose roots are the first warm starts above it.
_TOP_DEGREE = 8

#: Newton steps per start at most.
_STEPS = 30

#: Outermost distinct iterates (upper half plane) a count is tried below.
_TRIES = 3

#: Largest coefficient modulus taken (above it the closed-loop matrices may
#: exceed ``symbolic.plant_matrices.ENTRY_MAX``, which the map's route refuses
#: with a ValueError: the caller's route decides).
_COEF_MAX = 1e100


def _horner(z, cv, exps):
    """``p(z)``, ``p'(z)`` of the monic sparse polynomial ``sum_j cv[j]
    z**exps[j]`` (``cv[0] = 1``, ``exps`` descending, last 0), scalar ``z``
    (complex or real): Horner's rule over the gaps (powers by squaring)."""
    acc, accd = 1.0, 0.0
    for j in range(1, len(exps)):
        g = exps[j - 1] - exps[j]
        c = cv[j]
        if g == 1:
            accd = accd * z + acc
            acc = acc * z + c
        else:
            zg1 = z ** (g - 1)
            zg = zg1 * z
            accd = accd * zg + g * (acc * zg1)
            acc = acc * zg + c
    return acc, accd


def _disc(z, cv, acv, exps, nd, gamma, crel, tol=_RHO_TOL):
    """Radius of an inclusion disc about ``z`` (``acv`` the coefficients'
    moduli): the Newton disc of the module docstring; where it is wider than
    the tolerance (``2 e > tol max(1, |z|)``), the smaller of it and the
    Rouche disc of radius ``r = 2 num / den`` (``num = |p(z)| + gamma S``,
    ``den = |p'(z)| - gamma S'``), which holds exactly one root of every
    polynomial of the box where ``(num + r^2 / 2 S_2(|z| + r) (1 + crel))
    (1 + 1e-12) < den r (1 - 1e-12)``, ``S_2(x) = sum_j |c_j| e_j (e_j - 1)
    x^{e_j - 2}`` (:func:`analysis.polycluster._rouche_discs`, one cell).
    inf where the denominator is not positive or a value is not finite."""
    try:
        p, dp = _horner(z, cv, exps)
        az = abs(z)
        S, dS = _horner(az, acv, exps)
    except (OverflowError, ZeroDivisionError):
        return math.inf
    den = abs(dp) - gamma * dS
    if not den > 0.0:
        return math.inf
    num = abs(p) + gamma * S
    e = nd * num / den * (1.0 + 16.0 * _U)
    if not math.isfinite(e):
        return math.inf
    if 2.0 * e <= tol * max(1.0, az):
        return e
    r = 2.0 * num / den
    if not (math.isfinite(r) and r > 0.0):
        return e
    x = az + r
    try:
        S2 = sum(c * (k * (k - 1.0)) * x ** (k - 2) for c, k in zip(acv, exps) if k >= 2)
    except OverflowError:
        return e
    lhs = (num + 0.5 * r * r * S2 * (1.0 + crel)) * (1.0 + 1e-12)
    if lhs < den * r * (1.0 - 1e-12):
        return min(e, r * (1.0 + 1e-12))
    return e


def _polish(z, cv, exps):
    """Newton's method from ``z`` until a step is at most ``4 u |z|`` (or
    stops shrinking below ``1e-14 |z|``), at most ``_STEPS`` steps; None when
    an iterate is not finite.  A start only: what certifies is the disc."""
    last = math.inf
    for _ in range(_STEPS):
        try:
            p, dp = _horner(z, cv, exps)
            step = p / dp
        except (OverflowError, ZeroDivisionError):
            return None
        z = z - step
        a = abs(step)
        if not math.isfinite(a):
            return None
        az = abs(z)
        if a <= 4.0 * _U * az or (a <= 1e-14 * az and a >= 0.5 * last):
            break
        last = a
    return z if cmath.isfinite(z) else None


def _starts_low(cv, cols, nd):
    """Every root of the core polynomial (warm starts), degree <= 16: closed
    forms up to degree 3, companion eigenvalues above."""
    if nd == 1:
        return [complex(-cv[1])]
    if nd == 2:
        c = np.zeros(3)
        c[list(cols)] = cv
        b, d = c[1], c[2]
        disc = cmath.sqrt(b * b - 4.0 * d)
        r1 = (-b - disc) / 2.0 if b >= 0 else (-b + disc) / 2.0
        return [r1, d / r1] if r1 != 0 else [0j, complex(-b)]
    if nd == 3:  # Cardano (starts only: Newton polishes them)
        c = [0.0] * 4
        for col, v in zip(cols, cv):
            c[col] = v
        b, cc, d = c[1], c[2], c[3]
        p = cc - b * b / 3.0
        q = 2.0 * b ** 3 / 27.0 - b * cc / 3.0 + d
        u = (-0.5 * q + cmath.sqrt(0.25 * q * q + p ** 3 / 27.0)) ** (1.0 / 3.0)
        if u == 0:
            u = (-q) ** (1.0 / 3.0) if q else 0j
        w = complex(-0.5, 0.5 * math.sqrt(3.0))
        roots = []
        for k in range(3):
            uk = u * w ** k
            roots.append(uk - (p / (3.0 * uk) if uk != 0 else 0.0) - b / 3.0)
        return roots
    from .polystab import _companion_roots

    return list(_companion_roots(np.asarray(cv, dtype=float)[None, :], np.asarray(cols),
                                 nd)[0])


def _root_discs(cv, cols, exps, nd, gamma, crel):
    """Every root of the core polynomial with its Newton inclusion disc,
    ``[(z, e), ...]``, when the ``nd`` discs are pairwise disjoint (each then
    holds exactly one root of every polynomial of the box), else None."""
    acv = [abs(c) for c in cv]
    zs, es = [], []
    for z0 in _starts_low(cv, cols, nd):
        if not cmath.isfinite(z0):
            return None
        z = _polish(complex(z0), cv, exps)
        if z is None:
            return None
        e = _disc(z, cv, acv, exps, nd, gamma, crel)
        if not math.isfinite(e):
            return None
        zs.append(z)
        es.append(e)
    for i in range(nd):
        for j in range(i):
            if not abs(zs[i] - zs[j]) > (es[i] + es[j]) * (1.0 + 1e-12):
                return None
    return list(zip(zs, es))


def _all_roots(cv, cols, exps, nd, gamma, crel, tol):
    """The all-roots certificate (module docstring): ``(rho, ok)``."""
    discs = _root_discs(cv, cols, exps, nd, gamma, crel)
    if discs is None:
        return math.nan, False
    rho = max(abs(z) for z, _ in discs)
    ok = 2.0 * max(e for _, e in discs) <= tol * max(1.0, rho)
    return (rho, True) if ok else (math.nan, False)


def _rouche_top(cv, exps, nd, crel, radii, want):
    r"""True when for one ``R`` of ``radii`` Rouche's theorem against the top
    part proves ``want`` zeros in ``|w| < R``, for every polynomial of the box.

    Split at the largest gap of the exponents, ``p = z^e T + B`` (``T`` monic
    of degree ``d = nd - e <= 8``, ``e >= 2 d``: a long delay line; the split
    of :func:`analysis.polydelay.top_split`).  ``T``'s roots ``t_i`` with
    disjoint inclusion discs ``e_i`` (:func:`_root_discs`, ``gamma = 10 (d +
    1) eps + crel``: they hold the roots of every ``T`` of the box) give, on
    ``|w| = R``, ``|w^e T(w)| >= R^e prod_i (|R - |t_i|| - e_i)`` where every
    factor is positive (less ``4 u (R + |t_i|)``, the rounding of the modulus
    and the difference); every ``B`` of the box has ``|B(w)| <= (1 + gamma)
    sum_j |b_j| R^{e_j}``.  Where the first exceeds the second (with
    ``1e-12`` room for the rounding of these few operations), ``p`` has as
    many zeros in ``|w| < R`` as ``w^e T``: ``e`` plus the ``t_i`` inside."""
    t = len(exps)
    if t < 3:
        return False
    i = max(range(t - 1), key=lambda k: exps[k] - exps[k + 1])
    e = exps[i]
    d = nd - e
    if not 1 <= d <= _TOP_DEGREE or e < 2 * d:
        return False
    tcv = cv[: i + 1]
    tcols = [nd - x for x in exps[: i + 1]]
    texps = [x - e for x in exps[: i + 1]]
    gT = 10.0 * (d + 1) * np.finfo(float).eps + crel
    discs = _root_discs(tcv, tcols, texps, d, gT, crel)
    if discs is None:
        return False
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    tail = [(abs(c), x) for c, x in zip(cv[i + 1:], exps[i + 1:])]
    for R in radii:
        if not R > 0.0:
            continue
        low = R ** e
        inside = 0
        for z, ez in discs:
            # the rounding of |z| and of the difference: 4 u (R + |z|)
            gap = abs(R - abs(z)) - ez - 4.0 * _U * (R + abs(z))
            if not gap > 0.0:
                low = 0.0
                break
            low *= gap
            inside += abs(z) < R
        up = (1.0 + g) * sum(c * R ** x for c, x in tail)
        if low * (1.0 - 1e-12) > up * (1.0 + 1e-12) and e + inside == want:
            return True
    return False


def _top_starts(cv, cols, nd):
    """Roots of the top part (the terms of degree ``>= nd - _TOP_DEGREE``),
    upper half plane, nonzero: warm starts for the outermost roots."""
    top = [j for j, col in enumerate(cols) if col <= _TOP_DEGREE]
    deg = cols[top[-1]]
    if deg < 1:
        return []
    r = _starts_low([cv[j] for j in top], [cols[j] for j in top], deg)
    return [complex(z) for z in r if z.imag >= 0 and z != 0 and cmath.isfinite(z)]


def _count_below(cv, exps, nd, radii, crel, want):
    """True when for one ``R`` of ``radii`` the certified number of zeros in
    ``|w| < R`` is ``want``: the argument principle
    (:func:`analysis.polystab._circle_count`, one FFT for all radii) over the
    box of ``p(R w)`` of :func:`analysis.polycluster._count_inside` (each
    coefficient ``c_j R^{e_j}`` with half-width ``(gamma + (e_j + 4) u)
    |c_j R^{e_j}| (1 + 8 u)``), on ``K > 4 nd`` samples (a power of 2), then
    ``4 K`` and ``32 K`` for the radii not proved with fewer."""
    from .polystab import _circle_count

    radii = [R for R in radii if R > 0.0]
    if not radii:
        return False
    g = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    e = np.asarray(exps)
    a = np.zeros((len(radii), nd + 1))
    with np.errstate(all="ignore"):
        a[:, e] = np.asarray(cv) * np.asarray(radii, dtype=float)[:, None] ** e
    if not np.isfinite(a).all():
        a = a[np.isfinite(a).all(axis=1)]
        if not a.shape[0]:
            return False
    dev = np.abs(a)
    dev *= (g + (np.arange(nd + 1) + 4) * _U) * (1.0 + 8.0 * _U)
    K = 1 << max(3, int(math.ceil(math.log2(4 * nd + 1))))
    for k in (K, 4 * K, 32 * K):
        count, ok = _circle_count(a, dev, k)
        if (ok & (count == want)).any():
            return True
        if ok.all():
            return False
        a, dev = a[~ok], dev[~ok]
    return False


#: Fractions ``f`` of the first try's radii ``R = (1 - f) (|z| - e)`` below
#: the outermost iterate (besides the middle of the gap to the next start).
_FIRST_TRY = (0.05, 0.1, 0.3, 0.5)


def _candidate(z0, cv, acv, exps, nd, gamma, crel, tol):
    """``(|z|, z, e)`` of the iterate from ``z0`` (``Im >= 0``), where its disc
    is accepted (``2 e <= tol max(1, |z|)``), else None."""
    z = _polish(z0, cv, exps)
    if z is None:
        return None
    if z.imag < 0:
        z = z.conjugate()
    e = _disc(z, cv, acv, exps, nd, gamma, crel, tol)
    az = abs(z)
    if math.isfinite(e) and 2.0 * e <= tol * max(1.0, az):
        return az, z, e
    return None


def _outer_certificate(starts, cv, exps, nd, gamma, crel, tol):
    """The cluster certificate from the warm ``starts`` (module docstring):
    ``(rho, ok)``.

    First the outermost start alone: its disc and the counts below it at the
    radii of :data:`_FIRST_TRY` and the middle of the gap to the next start's
    modulus (one FFT for all).  Then every start, and the counts below the ``t``
    outermost disjoint discs, ``t = 1, 2, 3`` (the radius in the middle of the
    gap to the next disc)."""
    acv = [abs(c) for c in cv]
    starts = sorted(starts, key=lambda z: -abs(z))
    if not starts:
        return math.nan, False
    first = _candidate(starts[0], cv, acv, exps, nd, gamma, crel, tol)
    if first is not None:
        az, z, e = first
        inner = az - e
        q = 2 if z.imag > e else 1
        # below the iterate by 5-50 % and in the middle of the gap to the next
        # start, side by side (the README human loops: gaps of 9 and 54 %)
        radii = [(1.0 - f) * inner for f in _FIRST_TRY]
        if len(starts) > 1 and abs(starts[1]) < inner:
            radii.append(0.5 * (inner + abs(starts[1])))
        if (_rouche_top(cv, exps, nd, crel, radii, nd - q)
                or _count_below(cv, exps, nd, radii, crel, nd - q)):
            return az, True
    cand = [first] if first is not None else []
    for z0 in starts[1:]:
        c = _candidate(z0, cv, acv, exps, nd, gamma, crel, tol)
        if c is not None:
            cand.append(c)
    cand.sort(key=lambda t: -t[0])
    kept = []  # pairwise disjoint discs, the larger modulus first
    for az, z, e in cand:
        if all(abs(z - z2) > (e + e2) * (1.0 + 1e-12) for _, z2, e2 in kept):
            kept.append((az, z, e))
    for t in range(1, min(_TRIES, len(kept)) + 1):
        inner = min(az - e for az, _, e in kept[:t])
        nxt = kept[t][0] + kept[t][2] if t < len(kept) else -math.inf
        R = 0.5 * (inner + nxt) if math.isfinite(nxt) else 0.98 * inner
        if not (R > 0.0 and R < inner and R > max(nxt, 0.0)):
            continue
        q = sum(2 if z.imag > e else 1 for _, z, e in kept[:t])
        if (_rouche_top(cv, exps, nd, crel, [R], nd - q)
                or _count_below(cv, exps, nd, [R], crel, nd - q)):
            return kept[0][0], True
    return math.nan, False


def point_radius(cv, cols, nd, crel=0.0, tol=_RHO_TOL):
    """Certified spectral radius of one monic polynomial.

    Parameters
    ----------
    cv : sequence of float
        The nonzero coefficients, ``cv[0] = 1``.
    cols : sequence of int
        Their columns (power ``nd - col``), ascending, last ``nd``.
    nd : int
        Core degree (the roots at 0 beyond it stripped).
    crel : float
        Bound on the coefficients' relative error.
    tol : float
        Tolerance per unit of ``max(1, rho)``.

    Returns
    -------
    rho : float
        The spectral radius, within ``tol max(1, rho) / 2`` of the true one
        where ``ok`` (nan where not).
    ok : bool
        Certified (module docstring).
    """
    cv = [float(c) for c in cv]
    cols = [int(c) for c in cols]
    if nd == 0:
        return 0.0, True
    if cv[0] != 1.0 or cols[-1] != nd or not all(math.isfinite(c) for c in cv):
        return math.nan, False
    exps = [nd - c for c in cols]
    gamma = 10.0 * (nd + 1) * np.finfo(float).eps + crel
    if nd <= _ALL_ROOTS_MAX_DEGREE:
        return _all_roots(cv, cols, exps, nd, gamma, crel, tol)
    rho, ok = _outer_certificate(_top_starts(cv, cols, nd), cv, exps, nd, gamma, crel,
                                 tol)
    if ok:
        return rho, True
    from .polycluster import node_starts
    from .polyaberth import _scaled_roots

    roots = _scaled_roots(np.asarray(cv)[None, :], np.asarray(cols), nd)
    st = [complex(z) for z in node_starts(roots)[0] if cmath.isfinite(z)]
    return _outer_certificate(st, cv, exps, nd, gamma, crel, tol)


def point_verdict(task, user, params, tol=_RHO_TOL):
    """The design point's ``(rho, stable)`` when its radius is certified and
    its verdict ``rho < 1`` proved by it (``|rho - 1| > tol max(1, rho)``),
    else None (the caller's route decides: module docstring).

    ``params`` every keyword of the model at the point, scalars
    (:func:`analysis.spectral._resolve`'s dictionary).  Exceptions of the
    closed form are not raised here (None): the caller's route raises its own.
    """
    from .coupled import is_coupled
    from .spectral import _COEF_REL_MAX

    if is_coupled(task, user):
        return None
    from symbolic.plants import _structure_coefficients

    # the bound of every coefficient: the lifted human loop's (sensor slower
    # than the servo) per-column code is cheaper for one cell than its
    # bound="max" (0.20 against 0.27 ms), the other closed forms' "max"; both
    # bound every coefficient's rounding (their largest value is taken)
    try:
        lifted = user == "human" and float(params["sensor_period"]) > 1.5 * float(
            params["servo_period"])
        (cols, vals, _), rel = _structure_coefficients(
            task, user, **params, narrow=True, bound=True if lifted else "max")
    except (ValueError, TypeError, KeyError):
        return None
    crel = 0.0 if rel is None else float(np.max(rel, initial=0.0))
    cols, vals = np.ravel(cols).tolist(), np.ravel(vals).tolist()
    if not crel <= _COEF_REL_MAX or len(vals) != len(cols) or not vals:
        return None
    if not all(abs(v) <= _COEF_MAX for v in vals):  # also False for nan
        return None
    keep = [j for j, v in enumerate(vals) if v != 0.0]
    cols, vals = [cols[j] for j in keep], [vals[j] for j in keep]
    if not cols or cols[0] != 0:
        return None
    nd = cols[-1]
    rho, ok = point_radius(vals, cols, nd, crel, tol)
    if not ok or not abs(rho - 1.0) > tol * max(1.0, rho) * (1.0 + 1e-12):
        return None
    return float(rho), bool(rho < 1.0)
