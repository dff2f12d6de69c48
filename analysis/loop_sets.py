r"""The exact stable gain set of a user's loop: :func:`loop_gain_intervals`.

The D-decomposition of ``k L`` for a discrete-time python-control system,
described in :mod:`analysis.loops`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._common import _circle_crossings, _runs, _spectral_radius
from .stability import Crossing, StableSet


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


#: Largest loop order accepted (the crossing pencil is of size ``2n + 1`` and
#: dense: order 2000 takes about a minute and 200 MB on one core).
_MAX_ORDER = 2000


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
    """:func:`_assemble_proved` with no proofs: ``(pieces, closed, diffs)``."""
    return _assemble_proved(cands, lo, hi, rho, scale)[:3]


def _assemble_proved(cands, lo, hi, rho, scale, matrix_of=None):
    """Stable pieces of ``(lo, hi)`` from candidate crossings.

    Each sub-interval between consecutive candidates is decided at an
    interior point (spectral radius below ``1 - _RHO_MARGIN``); a candidate
    that is no crossing (:func:`_crossing_candidates`) joins its neighbours;
    every piece end between a stable and an unstable sub-interval is located
    by brentq on ``rho - 1`` between the two test points (so an approximate
    candidate still gives an exact end).  Ends of the range are closed when
    the loop is stable there.

    ``matrix_of(k)`` (the closed-loop matrix at ``k``; None: no proofs)
    proves what a piece claims at single points with the power/Stein
    certificate (:func:`analysis.matrix_verdict.matrix_verdicts`, on the
    side of the radius as computed): every sub-interval test point of a
    piece and every candidate inside a piece (one that is no crossing,
    radius in ``[1 - 1e-8, 1)``) (audit12: a piece shorter than the
    four tolerances :func:`_unresolved` looks at has no other check); a
    range end is closed only where it is proved.

    Returns ``(pieces, closed, diffs, unproved)``: diffs are the relative
    moves of the candidates to their located crossings; ``unproved`` the
    ``(k, rho, what)`` of every point not proved (``what`` "test point",
    "candidate" or "range end"; a range end is then left open).
    """
    from scipy.optimize import brentq

    b = _crossing_candidates(cands, rho)
    edges = [lo] + [x for x in b if lo < x < hi] + [hi]
    left, right = np.array(edges[:-1]), np.array(edges[1:])
    with np.errstate(invalid="ignore"):
        mids = np.where(np.isinf(right), 2.0 * np.abs(left) + left + scale,
                        0.5 * (left + right))
        near, far = np.minimum(np.abs(left), np.abs(right)), np.maximum(np.abs(left),
                                                                         np.abs(right))
        wide = np.isfinite(right) & (left * right >= 0.0) & (far > 1e3 * np.maximum(near, scale))
    # a sub-interval over many decades of one sign: toward an end the radius
    # can approach one (like 1/k toward a crossing at k ~ 1e14-1e17 where a
    # zero of L sits within rounding of the circle; like k toward an
    # open-loop root on it), so the middle, or any one point, may not tell
    # stable (audit2).  The number of unstable roots is the same at every
    # point of it: it is tested where the radius is farthest from one, among
    # points one decade apart from its small end, the geometric and the
    # arithmetic middle
    for i in np.nonzero(wide)[0]:
        base = max(near[i], scale)
        pts = [near[i] + base * 10.0 ** j for j in range(40)
               if near[i] + base * 10.0 ** j < 0.5 * far[i]]
        pts += [math.sqrt(base * far[i]), 0.5 * (near[i] + far[i])]
        pts = np.sign(left[i] + right[i]) * np.array(pts)
        r = np.asarray(rho(pts), dtype=float)
        dev = np.where(np.isfinite(r), np.abs(r - 1.0), -1.0)
        mids[i] = pts[int(np.argmax(dev))]
    stable = np.asarray(rho(mids)) + _RHO_MARGIN < 1.0
    # a candidate where the loop is not stable (radius >= 1, or inf where
    # 1 + kD = 0) always splits two stable neighbours: it is a point of no
    # stable piece, and a crossing the candidates missed lies on each side
    rho_b = np.asarray(rho(right[:-1])) if right.size > 1 else np.zeros(0)
    hard = ~(rho_b < 1.0)
    runs = _runs(stable, lambda j: not hard[j])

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

    def proved(ks):
        # the power/Stein certificate of the closed-loop matrices at ks, on
        # the side of the radius as computed (True: proved stable)
        from .matrix_verdict import matrix_verdicts

        if matrix_of is None or not ks:
            return [True] * len(ks)
        Ms = [matrix_of(k) for k in ks]
        out = [False] * len(ks)
        use = [i for i, M in enumerate(Ms) if M is not None and np.all(np.isfinite(M))]
        if use:
            st, ok = matrix_verdicts(np.stack([Ms[i] for i in use]))
            for i, s_, o in zip(use, np.atleast_1d(st), np.atleast_1d(ok)):
                out[i] = bool(s_) and bool(o)
        return out

    unproved = []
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
        if matrix_of is not None:
            pts = ([(float(mids[q]), "test point") for q in range(i, j + 1)]
                   + [(float(right[q]), "candidate") for q in range(i, j)]
                   + [(x, "range end") for x, cl in ((lo, lo_closed), (hi, hi_closed)) if cl])
            for (x, what), p in zip(pts, proved([x for x, _ in pts])):
                if not p:
                    unproved.append((x, float(rho(np.array([x]))[0]), what))
                    if what == "range end":
                        lo_closed = lo_closed and x != lo
                        hi_closed = hi_closed and x != hi
        pieces.append((a, c))
        closed.append((lo_closed, hi_closed))
    return pieces, closed, diffs, unproved


def _unproved_note(unproved):
    """The NOT certified reason of :func:`_assemble_proved`'s points not
    proved ("" when none, or only range ends left open, named)."""
    if not unproved:
        return ""
    from ._common import _first_few

    pts = [u for u in unproved if u[2] != "range end"]
    ends = [u for u in unproved if u[2] == "range end"]
    text = ""
    if pts:
        text += ("NOT certified: " + _first_few(
            pts, lambda u: f"the {u[2]} k = {u[0]!r} (rho {u[1]:.12g})")
            + " of the pieces not proved stable (no power/Stein certificate of the "
            "closed-loop matrix, analysis.matrix_verdict); ")
    if ends:
        text += ("range ends left open, their stability not proved (power/Stein): "
                 + ", ".join(f"k = {k!r} (rho {r:.12g})" for k, r, _ in ends) + "; ")
    return text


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


def _unresolved(matrix_of, pieces, lo, hi, scale, far=False):
    """Where double-precision eigenvalues cannot tell the side of the circle,
    or contradict a piece or a gap.

    Each piece is decided by the radius at one point (:func:`_assemble`);
    near a multiple root on the circle the computed eigenvalues carry errors
    of order ``sqrt(eps ||A||)`` (audit2: 2e-7 on a loop with roots at -1 and
    -0.99964, where a piece (14.86, 27.44) was reported and the exact
    arithmetic of the same matrices has (34.96, 38.80)).  At each piece's
    middle and quarter points, each gap's middle, and (``far``: a loop whose
    closed-loop matrix stays bounded as k grows, ``A - k/(1 + kD) B C``) for a
    piece up to ``inf`` at points a decade apart up to ``1e16`` times the scale (a
    crossing at a large gain the candidates missed: audit2, a biproper loop
    whose zeros lie within 1e-9 of the circle, unstable from k = 1.9e6, was
    stable to inf) the radius is computed three ways (the matrix, its
    transpose, an orthogonal similarity of it); their spread estimates the
    rounding.  Returns the first point of a piece whose radius is not below
    one by more than ten times the spread (and :data:`_RHO_MARGIN`), or of a
    gap whose radius is not above one by as much, as ``(k, radius,
    spread, in_piece)``, or None.
    """
    pts = []
    for a, b in pieces:
        if math.isinf(b):
            pts += [(2.0 * abs(a) + a + scale, True), (4.0 * abs(a) + a + 2 * scale, True)]
            pts += [(a + scale * 10.0 ** j, True) for j in range(1, 17)
                    if far and a + scale * 10.0 ** j > 4.0 * abs(a) + a + 2 * scale]
        elif b - a > 4 * _TOL * max(1.0, abs(a), abs(b)):
            pts += [(a + t * (b - a), True) for t in (0.25, 0.5, 0.75)]
    edges = [lo] + [e for p in pieces for e in p] + [hi]
    for a, b in zip(edges[0::2], edges[1::2]):
        if math.isfinite(b) and b - a > 4 * _TOL * max(1.0, abs(a), abs(b)):
            pts.append((0.5 * (a + b), False, _RHO_MARGIN))
    pts = [p if len(p) == 3 else (*p, _RHO_MARGIN) for p in pts]
    # each interior end: the radius one tolerance inside and outside must be
    # on its side of one beyond the rounding (a flat radius, audit2: c/(z - a)
    # with a = 1 - 3.3e-9, c = -5e-11, put brentq's end 2e-8 off)
    for a, b in pieces:
        for e, sgn in ((a, 1.0), (b, -1.0)):
            if lo < e < hi and math.isfinite(e) and b - a > 4 * _TOL * max(1.0, abs(e)):
                h = 2.0 * _TOL * max(1.0, abs(e))
                pts += [(e + sgn * h, True, 0.0), (e - sgn * h, False, 0.0)]
    rng = np.random.default_rng(0)
    for k, in_piece, floor in pts:
        M = matrix_of(k)
        if M is None or M.shape[0] == 0 or not np.all(np.isfinite(M)):
            continue
        Q = np.linalg.qr(rng.normal(size=M.shape))[0]
        r = [float(np.max(np.abs(np.linalg.eigvals(X)))) for X in (M, M.T, Q @ M @ Q.T)]
        spread = max(r) - min(r)
        room = max(floor, 10.0 * spread, 8.0 * np.finfo(float).eps * float(np.linalg.norm(M)))
        if (r[0] + room >= 1.0) if in_piece else (r[0] - room <= 1.0):
            return k, r[0], spread, in_piece
        if in_piece and floor > 0.0:
            # a piece's test point (middle, quarters, far points) proved
            # stable by the power/Stein certificate (audit11), not only by a
            # margin over the spread estimate
            from .matrix_verdict import matrix_verdicts

            st, ok = matrix_verdicts(M[None])
            if not (bool(st[0]) and bool(ok[0])):
                return k, r[0], math.nan, in_piece
    return None


def _resolution_note(bad):
    k, r, spread, in_piece = bad
    if math.isnan(spread):
        return (f"NOT certified: at k = {k:.10g}, in a piece of the set, the spectral "
                f"radius {r:.12g} is not proved below one (no power/Stein certificate "
                "of the closed-loop matrix, analysis.matrix_verdict); ")
    if abs(r - 1.0) <= max(_RHO_MARGIN, 10.0 * spread):
        return (f"NOT certified: at k = {k:.10g} the spectral radius {r:.12g} is within "
                f"its rounding of one (ten times the spread {spread:.2g} of the matrix's, "
                "its transpose's and an orthogonal similarity's radii, at least 8 eps "
                "||M||: roots near the circle nearly multiple, or the radius flat in k at "
                "a piece's end), so the side of the circle there is not resolved in "
                "double precision; ")
    return (f"NOT certified: at k = {k:.10g}, in a {'piece' if in_piece else 'gap'} of the "
            f"set, the spectral radius is {r:.12g}: a crossing the candidates missed "
            "(the set is wrong there); ")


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
    def matrix_of(k):
        return loop.closed(k)[0] if 1.0 + k * loop.D != 0.0 else None
    pieces, closed, diffs, unproved = _assemble_proved(breaks, lo, hi, loop.rho, scale,
                                                       matrix_of)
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
    bad = _unresolved(matrix_of, pieces, lo, hi, scale, far=loop.D != 0.0)
    note = _NOTE if bad is None else _resolution_note(bad) + _NOTE
    # the points of the pieces _assemble_proved could not prove (audit12)
    note = _unproved_note(unproved) + note
    if bad is None and any(u[2] != "range end" for u in unproved):
        bad = "unproved"
    return StableSet(parameter="k", intervals=tuple(pieces), method="d-decomposition",
                     tolerance=_TOL, crossings=crossings, bounds=(lo, hi), dt=loop.dt,
                     design={"loop": repr(L)}, closed=tuple(closed),
                     confirm_max_diff=max(diffs) if diffs else math.nan,
                     certified=bad is None, note=note)
