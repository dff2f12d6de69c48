r"""Your own loop: exact stable gain sets, checked margins and root loci of a
discrete-time python-control system.

vfstab's analyses of the paper's two tasks rest on three numerical tools that
do not depend on the fixture at all: the D-decomposition of a loop that is
affine and of rank one in a scalar gain, the gain-crossover pencil and an
eigenvalue cross-check of every figure.  This module hands them to a user's
own loop ``L`` (a SISO :class:`control.StateSpace` or
:class:`control.TransferFunction` with ``dt > 0``), closed by the unit
negative feedback of ``k L``:

.. math::

    x^+ = A x + B e, \quad y = C x + D e, \quad e = r - k y
    \;\Rightarrow\;
    A_{cl}(k) = A - \frac{k}{1 + k D} B C = A + \gamma\, u v',
    \quad \gamma = \frac{-k}{1 + kD},\; u = B,\; v = C .

The closed-loop matrix is rank one in ``gamma``, a linear-fractional (Moebius)
function of ``k`` that is monotone on each side of the pole ``k = -1/D``
(where ``1 + kD = 0`` and the loop is not well posed: a boundary of every
stable set that contains no such ``k``).  A closed-loop root is on the unit
circle at ``z = e^{jw}`` only where ``Q(z) = v'(zI - A)^{-1} u`` is real, and
then at ``gamma = 1/Q(z)`` (the pencil of :mod:`analysis._common`, ``w = 0``
and ``w = pi`` included, which python-control 0.10.2's
:func:`control.stability_margins` misses at ``z = -1``).  The number of
unstable roots is constant between two consecutive crossing gains, so each
candidate piece is confirmed by the eigenvalues at an interior point, and
every finite boundary is located a second time by
:func:`scipy.optimize.brentq` on ``spectral radius - 1``.

The state-space route keeps hidden modes: an uncontrollable or unobservable
unstable mode of a :class:`~control.StateSpace` makes every gain unstable
(internal stability), as it should.  A transfer function has none.

Examples
--------
The loop ``L = 0.5 / (z^2 - z)`` closes to ``z^2 - z + 0.5 k``: stable for
``0 < k < 2`` (a root pair crosses ``|z| = 1`` at ``k = 2``), so its gain
margin is 2 (python-control 0.10.2 reports it as infinite):

>>> import control
>>> L = control.tf([0.5], [1.0, -1.0, 0.0], 1.0)
>>> s = loop_gain_intervals(L)
>>> [(round(lo, 12), round(hi, 12)) for lo, hi in s.intervals]
[(0.0, 2.0)]
>>> round(loop_margins(L).gain_margin, 12)
2.0
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._common import (
    _circle_crossings,
    _gain_crossovers,
    _q_on_circle,
    _spectral_radius,
)
from .stability import Crossing, StableSet

__all__ = ["FamilyCertificate", "LoopMargins", "LoopRootLocus", "certify_family",
           "family_gain_intervals", "loop_gain_intervals", "loop_margins", "loop_root_locus"]

#: Boundary tolerance of :func:`loop_gain_intervals` (relative, ``max(1, |k|)``).
_TOL = 1e-9

#: A piece is reported stable only when its test point has spectral radius
#: below ``1 - _RHO_MARGIN``: eigenvalues carry rounding errors of order
#: ``eps ||A||``, and a loop with roots on the circle for a whole range of
#: gains (e.g. ``z^2 + (1 + k) z + 1``) must not read as stable.
_RHO_MARGIN = 1e-10

#: A candidate gain with spectral radius below ``1 - _CROSSING_TOL`` is no
#: unit-circle crossing (:func:`_crossing_candidates`).
_CROSSING_TOL = 1e-8

#: Largest order of :func:`family_gain_intervals` (its quadratic eigenvalue
#: problem has size ``2 n^2``: order 24 is a 1152-dimensional QZ, ~10 s).
_MAX_FAMILY_ORDER = 24

#: Largest loop order accepted (the crossing pencil is of size ``2n + 1`` and
#: dense: order 2000 takes about a minute and 200 MB on one core).
_MAX_ORDER = 2000


# --------------------------------------------------------------------------
# the loop
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Loop:
    A: np.ndarray
    B: np.ndarray  # (n,)
    C: np.ndarray  # (n,)
    D: float
    dt: float

    def closed(self, k):
        """Closed-loop matrices ``A - k/(1 + kD) B C`` for an array of gains."""
        k = np.atleast_1d(np.asarray(k, dtype=float))
        with np.errstate(divide="ignore", invalid="ignore"):
            gam = -k / (1.0 + k * self.D)
        return self.A[None] + gam[:, None, None] * np.outer(self.B, self.C)[None]

    def rho(self, k):
        """Spectral radii at an array of gains (inf where ``1 + kD = 0``)."""
        k = np.atleast_1d(np.asarray(k, dtype=float))
        out = np.full(k.shape, math.inf)
        ok = 1.0 + k * self.D != 0.0
        if np.any(ok):
            if self.A.shape[0] == 0:
                out[ok] = 0.0
            else:
                out[ok] = _spectral_radius(self.closed(k[ok]))
        return out


def _as_loop(L, name="L"):
    """``_Loop`` of a discrete-time SISO python-control system."""
    import control

    if not isinstance(L, (control.StateSpace, control.TransferFunction)):
        raise TypeError(
            f"{name} must be a python-control StateSpace or TransferFunction, "
            f"got {type(L).__name__}")
    if L.ninputs != 1 or L.noutputs != 1:
        raise ValueError(
            f"{name} must be SISO (1 input, 1 output), got {L.ninputs} inputs and "
            f"{L.noutputs} outputs")
    if not L.isdtime(strict=True):
        raise ValueError(f"{name} must be discrete-time (dt > 0 or True), got dt={L.dt!r}")
    dt = 1.0 if L.dt is True else float(L.dt)
    if isinstance(L, control.TransferFunction):
        num = np.atleast_1d(np.squeeze(np.asarray(L.num[0][0], dtype=float)))
        den = np.atleast_1d(np.squeeze(np.asarray(L.den[0][0], dtype=float)))
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise ValueError(f"{name} has non-finite coefficients")
        num = np.trim_zeros(num, "f")
        den = np.trim_zeros(den, "f")
        if den.size == 0:
            raise ValueError(f"{name} has a zero denominator")
        if num.size > den.size:
            raise ValueError(
                f"{name} is improper (numerator degree {num.size - 1} > denominator "
                f"degree {den.size - 1}): a discrete loop must be causal")
        A, B, C, D = _controllable_form(num, den)
    else:
        A, B, C, D = (np.asarray(x, dtype=float) for x in (L.A, L.B, L.C, L.D))
        if not all(np.all(np.isfinite(x)) for x in (A, B, C, D)):
            raise ValueError(f"{name} has non-finite matrices")
    n = A.shape[0]
    if n > _MAX_ORDER:
        raise ValueError(f"{name} has order {n}; at most {_MAX_ORDER} states are accepted")
    return _Loop(A=A.reshape(n, n), B=B.reshape(n), C=C.reshape(n), D=float(D.reshape(())),
                 dt=dt)


def _controllable_form(num, den):
    """Controllable canonical realisation of ``num/den`` (proper)."""
    den = den / den[0]
    num = num / (den[0] if den[0] else 1.0)
    n = den.size - 1
    num = np.concatenate([np.zeros(n + 1 - num.size), num]) / 1.0
    d = num[0]
    b = num[1:] - d * den[1:]  # strictly proper remainder
    A = np.zeros((n, n))
    if n:
        A[0, :] = -den[1:]
        A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    if n:
        B[0] = 1.0
    return A, B, b.copy(), np.array(d)


def _merge_close(cross):
    """One crossing per gain: candidates within ``_TOL max(1, |k|)`` of each
    other are one root pair meeting the circle (e.g. a double root at
    ``z = -1``, found at ``w = pi`` exactly and once more by the pencil near
    it).  The exact ``w = 0`` / ``w = pi`` candidate is kept where present."""
    cross = sorted(cross)
    out = []
    for c in cross:
        if out and abs(c[0] - out[-1][0]) <= _TOL * max(1.0, abs(c[0])):
            if c[1] in (0.0, math.pi) and out[-1][1] not in (0.0, math.pi):
                out[-1] = c
            continue
        out.append(c)
    return out


def _crossing_candidates(breaks, rho):
    """The candidates that can be unit-circle crossings.

    A gain at which the spectral radius is below ``1 - _CROSSING_TOL`` has
    every root strictly inside the circle, so it is no crossing and cannot
    bound a stable piece: dropping it is exact.  (Without this, a spurious
    candidate inside a stable range of a loop whose radius is within 1e-6 of
    one would split the range.)  The tolerance covers the rounding of a double
    root on the circle (order ``sqrt(eps)``); a pole at ``1 + kD = 0`` (radius
    inf) is kept.
    """
    b = np.asarray(sorted(set(float(x) for x in breaks)), dtype=float)
    if b.size == 0:
        return []
    r = rho(b)
    return [float(x) for x, ri in zip(b, r) if not ri < 1.0 - _CROSSING_TOL]


def _assemble(cands, lo, hi, rho, scale):
    """Stable pieces of ``(lo, hi)`` from candidate crossings.

    Each sub-interval between consecutive candidates is decided at an
    interior point (spectral radius below ``1 - _RHO_MARGIN``); a candidate
    that is no crossing (:func:`_crossing_candidates`) joins its neighbours;
    every piece end between a stable and an unstable sub-interval is located
    by brentq on ``rho - 1`` between the two test points (so an approximate
    candidate still gives an exact end).  Ends of the range are closed when
    the loop is stable there.

    Returns ``(pieces, closed, diffs)``: diffs are the relative moves of the
    candidates to their located crossings.
    """
    from scipy.optimize import brentq

    b = _crossing_candidates(cands, rho)
    edges = [lo] + [x for x in b if lo < x < hi] + [hi]
    left, right = np.array(edges[:-1]), np.array(edges[1:])
    with np.errstate(invalid="ignore"):
        mids = np.where(np.isinf(right), 2.0 * np.abs(left) + left + scale,
                        0.5 * (left + right))
        # a sub-interval over many decades of one sign is tested near its
        # small end, as the unbounded one is: at its far end (a crossing at
        # k ~ 1e17 where a zero of L sits within rounding of the circle) the
        # radius approaches one and the test could not tell stable
        near, far = np.minimum(np.abs(left), np.abs(right)), np.maximum(np.abs(left),
                                                                         np.abs(right))
        wide = np.isfinite(right) & (left * right >= 0.0) & (far > 1e3 * np.maximum(near, scale))
        mids = np.where(wide, np.sign(left + right) * np.sqrt(np.maximum(near, scale) * far),
                        mids)
    stable = np.asarray(rho(mids)) + _RHO_MARGIN < 1.0
    # a candidate where the loop is not stable (radius >= 1, or inf where
    # 1 + kD = 0) always splits two stable neighbours: it is a point of no
    # stable piece, and a crossing the candidates missed lies on each side
    rho_b = np.asarray(rho(right[:-1])) if right.size > 1 else np.zeros(0)
    hard = ~(rho_b < 1.0)
    runs = []
    i = 0
    while i < stable.size:
        if not stable[i]:
            i += 1
            continue
        j = i
        while j + 1 < stable.size and stable[j + 1] and not hard[j]:
            j += 1
        runs.append((i, j))
        i = j + 1

    def f(x):
        return float(rho(np.array([x]))[0]) - 1.0

    def locate(a, c, cand):
        """Crossing between test points a (one side) and c (other side)."""
        fa, fc = f(a), f(c)
        if not (math.isfinite(fa) and math.isfinite(fc)) or fa * fc > 0:
            return cand, None
        r = brentq(f, min(a, c), max(a, c), xtol=1e-15 * max(1.0, abs(cand)),
                   rtol=4 * np.finfo(float).eps, maxiter=400)
        d = abs(r - cand) / max(1.0, abs(cand))
        # an algebraically exact candidate (k = 0, z = +-1) within rounding stays
        return (cand if d < 1e-12 else float(r)), d

    def outer(k):
        # the other side of a piece end: the neighbour's test point, or the
        # end itself where the loop is unstable there (a range end, or a
        # candidate splitting two stable neighbours: a crossing lies between
        # it and the piece's test point even if no candidate found it)
        return k if math.isfinite(k) and not rho(np.array([k]))[0] < 1.0 else None

    pieces, closed, diffs = [], [], []
    for i, j in runs:
        a, c = float(left[i]), float(right[j])
        other = float(mids[i - 1]) if i > 0 and not stable[i - 1] else outer(a)
        if other is not None and math.isfinite(rho(np.array([a]))[0]):
            a, d = locate(other, float(mids[i]), a)
            if d is not None:
                diffs.append(d)
        other = float(mids[j + 1]) if j + 1 < stable.size and not stable[j + 1] else outer(c)
        if other is not None and math.isfinite(rho(np.array([c]))[0]):
            c, d = locate(float(mids[j]), other, c)
            if d is not None:
                diffs.append(d)
        lo_closed = i == 0 and math.isfinite(lo) and bool(rho(np.array([lo]))[0] + _RHO_MARGIN < 1.0)
        hi_closed = (j == stable.size - 1 and math.isfinite(hi)
                     and bool(rho(np.array([hi]))[0] + _RHO_MARGIN < 1.0))
        pieces.append((a, c))
        closed.append((lo_closed, hi_closed))
    return pieces, closed, diffs


#: What the gain sets of this module claim (:attr:`StableSet.note`).
_NOTE = ("every unit-circle crossing in range from a structured eigenvalue problem; each "
         "sub-interval decided by eigenvalues at an interior point (spectral radius below "
         "1 - 1e-10); every boundary located by brentq on rho - 1")


def _check_bounds(bounds):
    try:
        lo, hi = (float(x) for x in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be a pair (lo, hi) of numbers, got {bounds!r}") from None
    if math.isnan(lo) or math.isnan(hi) or not lo < hi or math.isinf(lo):
        raise ValueError(
            f"bounds must satisfy -inf < lo < hi <= inf, got ({lo!r}, {hi!r})")
    return lo, hi


def _unresolved(matrix_of, pieces, lo, hi, scale):
    """Where double-precision eigenvalues cannot tell the side of the circle.

    Each piece is decided by the radius at one point (:func:`_assemble`);
    near a multiple root on the circle the computed eigenvalues carry errors
    of order ``sqrt(eps ||A||)`` (audit2: 2e-7 on a loop with roots at -1 and
    -0.99964, where a piece (14.86, 27.44) was reported and the exact
    arithmetic of the same matrices has (34.96, 38.80)).  At each piece's
    middle and quarter points and each gap's middle the radius is computed
    three ways (the matrix, its transpose, an orthogonal similarity of it);
    their spread estimates the rounding.  Returns the first point whose
    distance of the radius from one is below ten times the spread (and
    :data:`_RHO_MARGIN`), as ``(k, radius, spread)``, or None.
    """
    pts = []
    for a, b in pieces:
        if math.isinf(b):
            pts += [2.0 * abs(a) + a + scale, 4.0 * abs(a) + a + 2 * scale]
        elif b - a > 4 * _TOL * max(1.0, abs(a), abs(b)):
            pts += [a + t * (b - a) for t in (0.25, 0.5, 0.75)]
    edges = [lo] + [e for p in pieces for e in p] + [hi]
    for a, b in zip(edges[0::2], edges[1::2]):
        if math.isfinite(b) and b - a > 4 * _TOL * max(1.0, abs(a), abs(b)):
            pts.append(0.5 * (a + b))
    rng = np.random.default_rng(0)
    for k in pts:
        M = matrix_of(k)
        if M is None or M.shape[0] == 0 or not np.all(np.isfinite(M)):
            continue
        Q = np.linalg.qr(rng.normal(size=M.shape))[0]
        r = [float(np.max(np.abs(np.linalg.eigvals(X)))) for X in (M, M.T, Q @ M @ Q.T)]
        spread = max(r) - min(r)
        if abs(r[0] - 1.0) <= max(_RHO_MARGIN, 10.0 * spread):
            return k, r[0], spread
    return None


def _resolution_note(bad):
    k, r, spread = bad
    return (f"NOT certified: at k = {k:.10g} the spectral radius {r:.12g} is within ten "
            f"times its rounding ({spread:.2g}: the matrix, its transpose and an "
            "orthogonal similarity of it disagree; roots near the circle are nearly "
            "multiple) of one, so the side of the circle there is not resolved in double "
            "precision; ")


# --------------------------------------------------------------------------
# stable gain set
# --------------------------------------------------------------------------
def loop_gain_intervals(L, bounds=(0.0, math.inf)):
    r"""Every interval of the gain ``k`` on which ``k L`` closes stably.

    Unit negative feedback of ``k L``; the closed loop is the state-space
    matrix ``A - k/(1 + kD) B C`` of the module docstring, asymptotically
    stable when its spectral radius is < 1.

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        Discrete-time SISO loop (``dt > 0``, or True for one unit).
    bounds : (float, float), optional
        Range of ``k`` searched, ``-inf < lo < hi <= inf`` (default
        ``(0, inf)``).  An unbounded end is exact: no crossing lies beyond
        the last one found, so the stability of the last sub-interval is
        constant and is decided at one interior point.

    Returns
    -------
    StableSet
        ``parameter = "k"``, ``method = "d-decomposition"``; the pieces are
        maximal open intervals of ``(lo, hi)`` with spectral radius < 1
        (decided at an interior point with a margin of 1e-10, so a range of
        gains with roots on the circle is not reported stable),
        boundaries exact to ``1e-9 max(1, |k|)`` (``confirm_max_diff``: the
        largest relative difference to an independent brentq root of
        ``rho - 1``).  ``crossings`` lists every unit-circle crossing in
        range, with ``z`` and its frequency (rad/s).

    Raises
    ------
    TypeError
        If ``L`` is not a python-control system.
    ValueError
        If it is not SISO, not discrete-time, improper, non-finite, larger
        than 2000 states, or ``bounds`` is not an interval.

    Examples
    --------
    A first-order lag ``L = 0.5/(z - 0.5)`` closes to ``z = 0.5 - 0.5 k``:
    stable for ``-1 < k < 3``.

    >>> import control
    >>> s = loop_gain_intervals(control.tf([0.5], [1.0, -0.5], 0.1), bounds=(-10, 10))
    >>> [(round(lo, 12), round(hi, 12)) for lo, hi in s.intervals]
    [(-1.0, 3.0)]
    """
    loop = _as_loop(L)
    lo, hi = _check_bounds(bounds)
    scale = max(1.0, abs(lo), abs(hi) if math.isfinite(hi) else 1.0)
    cross = []
    breaks = []
    if loop.D != 0.0:
        pole = -1.0 / loop.D
        if lo < pole < hi:
            breaks.append(pole)
    if lo < 0.0 < hi:
        # k = 0 (gamma = 0) is a crossing wherever the open loop has a pole on
        # the circle, which the pencil's polishing cannot resolve (Q infinite)
        breaks.append(0.0)
    if loop.A.shape[0] and np.any(loop.B) and np.any(loop.C):
        _, w, gam, z = _circle_crossings(loop.A[None], loop.B[None], loop.C[None])
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.where(np.isinf(gam), np.nan, -gam / (1.0 + gam * loop.D))
        for x, wi, zi in zip(k, w, z):
            if np.isfinite(x) and lo < x and (x < hi if math.isfinite(hi) else True):
                cross.append((float(x), float(wi), complex(zi)))
        cross = _merge_close(cross)
        breaks += [c[0] for c in cross]
    pieces, closed, diffs = _assemble(breaks, lo, hi, loop.rho, scale)
    ends = np.array(sorted({b for p in pieces for b in p if math.isfinite(b)}))

    def located(x):
        # the piece end this crossing became (brentq moves it by < 1e-6)
        if ends.size:
            e = ends[np.argmin(np.abs(ends - x))]
            if abs(e - x) <= 1e-6 * max(1.0, abs(x)):
                return float(e), True
        return x, False

    crossings = [Crossing(value=v, frequency=wi / loop.dt, z=zi, boundary=bnd)
                 for (v, bnd), wi, zi in
                 ((located(x), wi, zi) for x, wi, zi in sorted(cross))]
    # a piece end no candidate gave (located by brentq from an unstable end
    # or candidate, _assemble): its crossing from the eigenvalues there
    named = {c.value for c in crossings}
    for b in (e for e in ends if lo < e < hi and float(e) not in named
              and 1.0 + e * loop.D != 0.0):
        lam = np.linalg.eigvals(loop.closed(float(b))[0])
        zc = lam[np.argmax(np.abs(lam))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=float(b), frequency=abs(np.angle(zc)) / loop.dt,
                                  z=zc, boundary=True))
    crossings = tuple(sorted(crossings, key=lambda c: c.value))
    bad = _unresolved(lambda k: loop.closed(k)[0] if 1.0 + k * loop.D != 0.0 else None,
                      pieces, lo, hi, scale)
    return StableSet(parameter="k", intervals=tuple(pieces), method="d-decomposition",
                     tolerance=_TOL, crossings=crossings, bounds=(lo, hi), dt=loop.dt,
                     design={"loop": repr(L)}, closed=tuple(closed),
                     confirm_max_diff=max(diffs) if diffs else math.nan,
                     certified=bad is None,
                     note=_NOTE if bad is None else _resolution_note(bad) + _NOTE)


# --------------------------------------------------------------------------
# margins
# --------------------------------------------------------------------------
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
    if not stable or piece is None:
        return LoopMargins(stable=False, spectral_radius=rho, gain_margin=None,
                           lower_gain_margin=None, phase_crossover_frequency=math.nan,
                           phase_margin_deg=None, crossover_frequency=math.nan,
                           crossover_frequencies=(), delay_margin_s=None, dt=dt,
                           control=_control_check(L, None, None))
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
    wc = _gain_crossovers(A2, u2, v2, 1.0) if np.any(v2) else np.zeros(0)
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
                       control=_control_check(L, gm, pm))


# --------------------------------------------------------------------------
# root locus
# --------------------------------------------------------------------------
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


# --------------------------------------------------------------------------
# a gain entering a state-space family affinely (any rank)
# --------------------------------------------------------------------------
def _family_matrices(family, dt):
    """``(A0, A1, dt)`` of ``A(k) = A0 + k A1``, checked at extra gains."""
    import control

    def A_of(k):
        sys = family(k)
        if isinstance(sys, control.LTI):
            if not sys.isdtime(strict=True):
                raise ValueError(
                    f"family({k!r}) must be discrete-time (dt > 0), got dt={sys.dt!r}")
            return np.asarray(control.ss(sys).A, dtype=float), (
                1.0 if sys.dt is True else float(sys.dt))
        A = np.asarray(sys, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(
                f"family({k!r}) must return a square matrix or a python-control "
                f"system, got shape {A.shape}")
        return A, dt

    if isinstance(family, tuple) and len(family) == 2:
        A0, A1 = (np.asarray(x, dtype=float) for x in family)
        if A0.shape != A1.shape or A0.ndim != 2 or A0.shape[0] != A0.shape[1]:
            raise ValueError(
                f"family=(A0, A1) must be two square matrices of one shape, got "
                f"{A0.shape} and {A1.shape}")
        fdt = dt
    elif callable(family):
        (A0, fdt), (Ak, _) = A_of(0.0), A_of(1.0)
        A1 = Ak - A0
        for k in (-0.7, 2.3):
            Ak, _ = A_of(k)
            scale = max(1.0, float(np.max(np.abs(A0))), float(np.max(np.abs(A1))) * abs(k))
            if Ak.shape != A0.shape or np.max(np.abs(Ak - A0 - k * A1)) > 1e-9 * scale:
                raise ValueError(
                    "family(k) is not affine in k (checked at k = -0.7, 0, 1, 2.3); "
                    "write the gain as feedback of a loop and use loop_gain_intervals")
    else:
        raise TypeError(
            f"family must be a callable k -> system/matrix or a pair (A0, A1), got "
            f"{type(family).__name__}")
    if not (np.all(np.isfinite(A0)) and np.all(np.isfinite(A1))):
        raise ValueError("family has non-finite matrices")
    if A0.shape[0] > _MAX_FAMILY_ORDER:
        raise ValueError(
            f"family has order {A0.shape[0]}; at most {_MAX_FAMILY_ORDER} states are "
            f"accepted (the crossing problem has size 2 n^2)")
    if not (isinstance(fdt, (int, float)) and fdt > 0 and math.isfinite(fdt)):
        raise ValueError(f"dt must be a positive sampling time (s), got {fdt!r}")
    return A0, A1, float(fdt)


def family_gain_intervals(family, bounds=(0.0, math.inf), *, dt=1.0):
    r"""Exact stable set of a gain entering a state-space family affinely.

    For ``A(k) = A0 + k A1`` of any rank, a root on the unit circle at
    ``e^{jw}`` comes with its conjugate ``e^{-jw} = 1/e^{jw}`` (a real
    matrix), so ``A(k) \otimes A(k)`` has the eigenvalue 1:

    .. math::

        \det\big((A_0 \otimes A_0 - I) + k (A_0 \otimes A_1 + A_1 \otimes A_0)
        + k^2 (A_1 \otimes A_1)\big) = 0,

    a quadratic eigenvalue problem in ``k`` (Stephanos' theorem) solved by QZ
    on its companion linearisation.  Its real eigenvalues contain every
    crossing gain (and spurious ones, where two eigenvalues off the circle
    have product 1: harmless extra candidates).  Each sub-interval between
    candidates is decided at an interior point by eigenvalues (spectral
    radius below ``1 - 1e-10``) and each boundary is located again by brentq
    on ``rho - 1``.

    Parameters
    ----------
    family : callable or (A0, A1)
        ``family(k)`` returning a discrete-time python-control system (its
        ``A`` is used) or a square matrix, affine in ``k`` (checked at four
        gains); or the pair ``(A0, A1)``.
    bounds : (float, float), optional
        Range of ``k``, ``-inf < lo < hi <= inf``.
    dt : float, optional
        Sampling time (s) when the family gives matrices (default 1).

    Returns
    -------
    StableSet
        ``parameter = "k"``, ``method = "kronecker"``; frequencies of the
        crossings in rad/s.

    Raises
    ------
    TypeError, ValueError
        For a family that is not affine, not square, larger than 24 states,
        or bounds that are not an interval.

    Examples
    --------
    ``A(k) = [[0, 1], [-k, 1]]`` has ``z^2 - z + k``: stable for ``0 < k < 1``
    (Jury; the pair crosses at ``e^{+-j pi/3}`` at ``k = 1``).

    >>> s = family_gain_intervals((np.array([[0.0, 1.0], [0.0, 1.0]]),
    ...                            np.array([[0.0, 0.0], [-1.0, 0.0]])))
    >>> [(round(lo, 12), round(hi, 12)) for lo, hi in s.intervals]
    [(0.0, 1.0)]
    """
    from scipy.linalg import eigvals

    A0, A1, dt = _family_matrices(family, dt)
    lo, hi = _check_bounds(bounds)
    n = A0.shape[0]
    eye = np.eye(n * n)
    K0 = np.kron(A0, A0) - eye
    K1 = np.kron(A0, A1) + np.kron(A1, A0)
    K2 = np.kron(A1, A1)
    m = n * n
    # companion linearisation of K0 + k K1 + k^2 K2: [[0, I], [-K0, -K1]] - k [[I, 0], [0, K2]]
    Mbig = np.block([[np.zeros((m, m)), np.eye(m)], [-K0, -K1]])
    Ebig = np.block([[np.eye(m), np.zeros((m, m))], [np.zeros((m, m)), K2]])
    with np.errstate(all="ignore"):
        lam = eigvals(Mbig, Ebig) if m else np.zeros(0)
    lam = lam[np.isfinite(lam)]
    # near-multiple crossings make the QZ eigenvalues ill-conditioned (a near
    # double root of A(k) on the circle is a near quadruple eigenvalue of the
    # Kronecker product: errors ~ eps^(1/4)); extra candidates are harmless,
    # every boundary is located again by brentq
    real = lam[np.abs(lam.imag) <= 1e-3 * np.maximum(1.0, np.abs(lam))].real
    # the K0 = 0 direction (k = 0 where A0 has a root on the circle) is covered:
    # 0 is always a candidate when it lies inside the range
    cand = sorted({float(x) for x in real if lo < x and (x < hi if math.isfinite(hi) else True)}
                  | ({0.0} if lo < 0.0 < hi else set()))

    def rho(k):
        k = np.atleast_1d(np.asarray(k, dtype=float))
        if n == 0:
            return np.zeros(k.shape)
        return _spectral_radius(A0[None] + k[:, None, None] * A1[None])

    scale = max(1.0, abs(lo), abs(hi) if math.isfinite(hi) else 1.0)
    pieces, closed, diffs = _assemble(cand, lo, hi, rho, scale)
    crossings = []
    for b in sorted({e for p in pieces for e in p if e not in (lo, hi)}):
        lam_b = np.linalg.eigvals(A0 + b * A1)
        zc = lam_b[np.argmax(np.abs(lam_b))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=b, frequency=abs(np.angle(zc)) / dt, z=zc,
                                  boundary=True))
    bad = _unresolved(lambda k: A0 + k * A1, pieces, lo, hi, scale)
    return StableSet(parameter="k", intervals=tuple(pieces), method="kronecker",
                     tolerance=_TOL, crossings=tuple(sorted(crossings, key=lambda c: c.value)),
                     bounds=(lo, hi), dt=dt, design={"family": repr(family)},
                     closed=tuple(closed), certified=bad is None,
                     note=_NOTE if bad is None else _resolution_note(bad) + _NOTE,
                     confirm_max_diff=max(diffs) if diffs else math.nan)


# --------------------------------------------------------------------------
# LMI certificate of a user's parameter-dependent family
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class FamilyCertificate:
    """Robust stability certificate of a user's family ``A(theta)`` over a box.

    Attributes
    ----------
    status : {"certified", "infeasible", "unverified"}
        Only ``"certified"`` means stable (the numpy check of the solver's
        point passed, see :class:`analysis.lmi.LyapunovCertificate`).
    certificate : analysis.lmi.LyapunovCertificate
        The SDP result on the polytope's vertices.
    polytope : analysis.lmi.BernsteinPolytope
        Vertices (Bernstein control points), box, degrees, fit error and the
        remainder bound carried as a norm-bounded perturbation.
    dt : float
        Sampling time (s).
    """

    status: str
    certificate: object
    polytope: object
    dt: float

    @property
    def certified(self):
        """True only for a verified certificate."""
        return self.status == "certified"

    @property
    def proof(self):
        """``"lmi"`` when the claim is proved (a polynomial family, whose
        Bernstein hull contains it exactly), ``"numerical enclosure"`` when
        the family is not polynomial in the parameters (the hull plus a
        remainder estimated from samples), None when not certified."""
        if not self.certified:
            return None
        return "lmi" if self.polytope.polynomial else "numerical enclosure"

    @property
    def claim(self):
        """One sentence: what a ``"certified"`` status states, and under which
        assumption on the time variation."""
        box = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in zip(
            self.polytope.names, self.polytope.lower, self.polytope.upper))
        hull = ("" if self.polytope.polynomial else
                f" (Bernstein approximation plus a sampled remainder bound "
                f"{self.polytope.remainder:.2g}: a numerical enclosure, not a proof)")
        return (f"x[k+1] = A(theta[k]) x[k] is exponentially stable for every "
                f"sequence theta[k] with {box or 'fixed parameters'}, changing "
                f"arbitrarily at every sample{hull}")

    def to_dict(self):
        """JSON-ready summary."""
        return {"status": self.status, "certified": self.certified, "proof": self.proof,
                "claim": self.claim, "formulation": self.certificate.formulation,
                "dt": self.dt, "vertices": int(self.certificate.n_vertices),
                "contraction": (None if not math.isfinite(self.certificate.contraction)
                                else float(self.certificate.contraction))}


def certify_family(family, box, *, formulation="common", dt=1.0, max_degree=3,
                   solver="CLARABEL", margin=1e-7):
    """LMI certificate of a user's parameter-dependent family over a box.

    The family is enclosed in the convex hull of its Bernstein control points
    (:func:`analysis.lmi.bernstein_polytope`; exact for a polynomial family,
    else plus a sampled remainder) and a common quadratic or poly-quadratic
    (Daafouz-Bernussou) Lyapunov function is sought for that hull
    (:func:`analysis.lmi.common_lyapunov`, :func:`analysis.lmi.poly_lyapunov`),
    then checked with numpy.  Either certifies stability for parameters that
    change *arbitrarily at every sample* inside the box
    (:attr:`FamilyCertificate.claim`).

    Parameters
    ----------
    family : callable
        ``family(**theta)`` with one keyword per box entry, returning a square
        matrix or a discrete-time python-control system (its ``A``).
    box : dict
        ``name -> (lo, hi)``, at least one entry, ``lo <= hi`` finite.
    formulation : {"common", "poly"}, optional
    dt : float, optional
        Sampling time (s) when the family gives matrices.
    max_degree : int, optional
        Largest polynomial degree tried per parameter (1 to 6).
    solver, margin
        As for :func:`analysis.lmi.common_lyapunov`.

    Returns
    -------
    FamilyCertificate

    Examples
    --------
    ``x+ = [[0.5, theta], [0, 0.5]] x`` with ``|theta| <= 0.3``: certified
    (``P = diag(1, p)`` works for large ``p``).

    >>> r = certify_family(lambda theta: [[0.5, theta], [0.0, 0.5]],
    ...                    {"theta": (-0.3, 0.3)})
    >>> r.status, r.proof
    ('certified', 'lmi')
    """
    import control

    from .lmi import bernstein_polytope, common_lyapunov, poly_lyapunov

    if not isinstance(box, dict) or not box:
        raise ValueError(f"box must be a non-empty dict name -> (lo, hi), got {box!r}")
    names = tuple(box)
    try:
        lower = [float(box[k][0]) for k in names]
        upper = [float(box[k][1]) for k in names]
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"box values must be pairs (lo, hi) of numbers, got {box!r}") from None
    for k, a, b in zip(names, lower, upper):
        if not (math.isfinite(a) and math.isfinite(b) and a <= b):
            raise ValueError(f"box[{k!r}] must satisfy finite lo <= hi, got ({a!r}, {b!r})")
    if formulation not in ("common", "poly"):
        raise ValueError(f"formulation must be 'common' or 'poly', got {formulation!r}")
    if isinstance(max_degree, bool) or not isinstance(max_degree, int) or not 1 <= max_degree <= 6:
        raise ValueError(f"max_degree must be an integer in [1, 6], got {max_degree!r}")
    if not callable(family):
        raise TypeError(f"family must be callable, got {type(family).__name__}")
    fdt = [dt]

    def one(theta_row):
        sys = family(**dict(zip(names, (float(x) for x in theta_row))))
        if isinstance(sys, control.LTI):
            if not sys.isdtime(strict=True):
                raise ValueError(f"family(...) must be discrete-time, got dt={sys.dt!r}")
            fdt[0] = 1.0 if sys.dt is True else float(sys.dt)
            return np.asarray(control.ss(sys).A, dtype=float)
        return np.asarray(sys, dtype=float)

    def fun(theta):
        return np.stack([one(row) for row in np.atleast_2d(theta)])

    poly = bernstein_polytope(fun, names, lower, upper, max_degree=max_degree)
    solve = common_lyapunov if formulation == "common" else poly_lyapunov
    cert = solve(poly.vertices, solver=solver, margin=margin, perturbation=poly.remainder)
    return FamilyCertificate(status=cert.status, certificate=cert, polytope=poly, dt=fdt[0])
