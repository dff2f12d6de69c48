r"""Certified phase and delay margins over an operator box.

The loop broken at the fixture's input is ``L = g b / a`` with the closed
loop ``p = a + g b`` (:mod:`analysis.robust_bnb`; ``g = k_d / (1 - k_d)``,
the loop of :func:`analysis.margins`).  A root of ``a + g e^{j theta} b`` on
the unit circle at ``z = e^{jw}`` is a gain crossover (``|L| = 1``) whose
phase is turned onto ``-1`` by ``e^{j theta}``: ``theta = -angle(-L)``
(mod ``2 pi``).  So, for a box whose every operator is stable at ``g``
(the robust ``k_d`` set, certified):

* the phase margin of every operator is at least ``phi`` iff
  ``a + g e^{j theta} b`` has no root on the unit circle for
  ``|theta| <= phi``, ``w`` in ``[0, pi]`` (the conjugate frequencies give
  ``-theta``), every operator;
* the delay margin of every operator is more than ``tau`` (s) iff
  ``a + g e^{-j w tau' / dt} b`` has no root at ``e^{jw}`` for ``0 <= tau'
  <= tau``, ``w`` in ``(0, pi]`` (``dt`` the loop's sample period; the
  margin of :func:`analysis.margins`, the smallest ``lag / w_c`` over the
  crossovers, ``lag`` in ``[0, 2 pi)``).

Both are zero exclusions with one more axis, the rotation ``theta``, proved
by the branch and bound of :mod:`analysis.robust_bnb` with the real gain
interval replaced by an arc of complex gains ``g e^{j theta}``: on a row the
polynomial lies in the convex hull of its sets at the arc's ends plus a
disc of radius ``sag |b|`` (``sag = g (1 - cos(dtheta/2))`` the arc's
distance from its chord, ``|b|`` bounded by the cell's absolute Chebyshev
sums).  For the delay the arc of a frequency row is ``[0, w_hi tau/dt]``
(capped at ``2 pi``), kept a superset when the row is split.

The worst margin is bracketed: the smallest margin of sampled operators (a
grid of the box, then each operator the branch and bound reports inside a
failing cell) is an upper bound attained by a real operator; the branch and
bound then proves the bound ``(1 - rtol)`` below it (or finds an operator
with a smaller margin, which becomes the new upper bound).  An operator
cell undecided at the work bound leaves the margin NOT proved (the sampled
upper bound only).

Rounding of the gain paths (audit16).  Items 7-10 continue the derivation of
:func:`analysis.robust_inner._cell_parts` (items 1-6: ``u = 2^-53``, ``L = 8``
ulp the assumption on numpy's ``exp``, here also on ``np.cos`` and on
``np.exp(1j * t)`` at the paths' own arguments; ``S_e = sum |a| + |g_e| sum
|b|`` at the computed end gain ``g_e`` of set ``e``; ``|g|`` the path's gain,
``hi = c + r`` the sector disc's far end).  The disc test proves zero
excluded from the sets at the computed ends ``g_e`` (each with items 1-6 at
its own ``S_e``), so from their convex hull widened by ``sag`` times a bound
of ``|b|``; a gain of the path must lie in that hull within ``sag`` plus the
following, each bounded as an absolute distance of gains:

7. geometry: for floats ``t1 <= t2``, ``x = t2 - t1`` exact and ``x < pi``,
   every ``g e^{jt}`` (``t`` in ``[t1, t2]``) is within ``|g| (1 - cos(x/2))``
   of the chord ``[g e^{jt1}, g e^{jt2}]`` (turned so that the chord is
   vertical at ``|g| cos(x/2)``: the arc's points have ``|Im| <= |g| sin(x/2)``,
   so they project into the chord, and ``Re`` in ``[|g| cos(x/2), |g|]``); the
   sector of angle ``x`` of the disc ``(c, r)`` is the triangle of ``c`` and
   the two ends plus the circular segment, whose points project into the
   chord likewise: within ``r (1 - cos(x/2))``.  For ``x >= pi``: ``2|g|`` of
   an end, ``r`` of the centre.  The branch ``fl(x) < fl(pi)`` implies ``x <
   pi`` (rounding is monotone, ``pi`` rounds to ``fl(pi)``).
8. ``sag`` in floats: ``c^ = np.cos(0.5 fl(x))`` within ``L ulp <= 2 L u`` of
   ``cos(fl(x)/2)``, which is within ``u (x/2) sin(x/2) < 1.58 u`` of
   ``cos(x/2)``; ``1 - c^`` exact for ``c^ >= 1/2`` (Sterbenz), else one
   rounding ``<= u``; the product one more ``<= u |g|``: ``|sag - |g| (1 -
   cos(x/2))| <= (2L + 3.58) u |g| = 19.6 u |g|``.  The bound is absolute:
   the cancellation in ``1 - c^`` makes the error large against the sag of a
   short arc (for ``x < 2^-26`` ``c^`` may be 1 and ``sag`` 0), not against
   this bound, which is what the disc pays (so no cancellation-free form such
   as ``2 sin^2(x/4)`` is needed: item 9 is of the same size).  The sector's
   ``fl(fl(g r) (1 - c^))``: ``(2L + 4.58) u |g| r <= 10.3 u |g| hi`` (``r <
   hi/2``).
9. the computed ends: ``1j * t`` is exactly ``0 + j t``; the parts of
   ``np.exp`` within ``L ulp <= 2 L u |part|`` of ``cos t``, ``sin t``, so
   ``|e^ - e^{jt}| <= 2 L u``; the real ``g`` times it rounds each part once:
   ``|g_e - g e^{jt}| <= (2L + 1)(1 + u) u |g| < 17.1 u |g|``.  The sector's
   vertices ``g (c + r e^)`` (three roundings on ``e^``, each ``<= u |g|
   hi``): within ``((2L + 1) r + 2 hi) u |g| <= (L + 2.5) u |g| hi = 10.5 u |g|
   hi``, its centre ``fl(g c)`` within ``u |g| hi``; and ``c, r`` themselves
   (``lo, hi`` three roundings each from ``alpha``, two more for ``c`` and
   ``r``): ``|c^ - c| + |r^ - r| <= 4 u hi + 3 u lo <= 7 u hi``, so the exact
   disc of ``alpha`` lies in the computed one widened by ``7 u |g| hi``.  A
   gain ``sum_e l_e g e^{jt_e} + delta`` of the path (``|delta|`` the true sag)
   is ``sum_e l_e g_e + delta + sum_e l_e (g e^{jt_e} - g_e)``: within the
   true sag plus the largest end error.
10. the rows' t-coverage: a split's midpoint ``fl(0.5 fl(t1 + t2))`` lies in
    ``[t1, t2]`` (``2 t1``, ``2 t2`` are floats; rounding is monotone) and
    both halves share it, so splitting loses no ``t``.  ``hi_of_w`` is
    non-decreasing in ``w`` for every caller (:func:`_phase_arc` constant;
    :func:`_delay_arc` ``min(w s, 2 pi)``, ``s >= 0`` checked), so a row
    ``[w - rw, w + rw]`` needs ``t`` up to ``hi*(w + rw)`` (exact) only, and
    ``clip`` keeps up to ``hi(fl(w + rw)) >= hi*(w + rw) - D``.  By induction
    (initial rows, exact ``t`` splits, frequency splits that intersect the
    parent's ``t`` range with ``(-inf, hi(top)]``) the live rows at every
    ``w'`` cover ``t`` in ``[lo, hi*(w') - D]``; a row that ``clip`` drops
    (``t1 > t2``) holds only ``t`` in ``(hi(top), hi*(top)]``, within ``D`` of
    its sibling's.  So every gain of the path is within ``|g| D`` of a live
    row's.  ``D``: phase, ``math.radians`` is two roundings of ``lower pi /
    180``: ``D <= 2.36 u pi = 7.42 u``; the full circle ``[-fl(pi), fl(pi)]``
    misses ``2 (pi - fl(pi)) < 2.2 u``.  Delay, ``s = fl(lower / dt)``,
    ``fl(w + rw)`` and their product: ``>= (1 - u)^3`` of the exact, ``D <=
    3 u 2 pi (1 + 3u) < 18.9 u`` (the cap ``2 fl(pi)`` misses ``2.2 u`` of the
    circle, which ``t = 0`` covers within that); and where item 6 leaves the
    top gap ``w'`` in ``(top, pi]`` (``top >= pi - 82 u``), ``hi*(w') -
    hi*(top) <= s (pi - top) <= 164.1 u`` while ``s (pi - 82 u) < 2 pi``
    (else ``hi*`` is ``2 pi`` on the whole gap); the other gaps go to the row
    above, whose ``t`` range reaches ``hi*(w')``, at most ``164 u`` away
    (the float ends of the two rows by it within ``82 u`` of the exact
    tiling, item 6's bound), so the delay arc pays item 6 twice: ``82 m``
    more.
    Sector: ``[0, 2 fl(pi)]`` misses ``2.2 u`` of angle at radius ``r``:
    ``1.1 u |g| hi``.

Sums (:data:`_E_PHASE`, :data:`_E_DELAY`, :data:`_E_SECTOR`): phase ``19.6 +
17.1 + 7.42 = 44.2 <= 45 u |g|``; delay ``19.6 + 17.1 + 18.9 + 164.1 = 219.7
<= 221 u |g|`` (``56 u |g|`` where the top gap is capped); sector ``10.3 +
10.5 + 7 + 1.1 = 28.9 <= 29 u |g| hi``.  Times ``|b| <= sum |b| + eps_b``
(``eps_b`` the family's own bound): for an arc ``E u |g| (sum |b| + eps_b) <=
2 E u S_e`` (``|g| sum |b| <= S_e (1 + 18 u)``; ``|g| eps_b <= S_e``, a term of
``R``: item 5's premise); for the sector, with ``E |g| hi <= 16 K^2``
(checked) and ``|g| hi <= 2 |g c|`` (``c >= hi/2``), ``E u |g| hi (sum |b| +
eps_b) <= 48 K^2 u sum |b| + 2 E u S_e``, where the allowance ``rnd (1 +
|g_e|) = 64 K^2 u (sum |a| + sum |b|)(1 + |g_e|) >= 64 K^2 u (S_e + sum |b|)``
holds the first.  Two more items, shared with the real gain route, which
items 1-6 leave out: the sums :func:`_cell_parts` forms over all ``n_alpha``
terms and the ``sag`` term's own computation.  Each of ``ra, rb`` (``K`` then
``n_alpha`` terms), ``ka, kb`` (``n_alpha K`` products, less the constant
term's ``K``), ``k2a, k2b``, ``babs`` and ``b_row`` (``d + 21`` more) is a
float sum of at most ``n_c = (n_alpha + 1) K + 2`` non-negative terms, within
``gamma_{n_c + d + 22}`` of its value (``b_row`` bounds ``|b|`` on the
gaps' points too: its ``rnd >= 64 K^2 u sum |b|`` holds items 1-2 and ``164 m
u sum |b|``), except that ``ka`` is a difference:
``|ka^ - ka| <= gamma_{n_c} (ka + sum_k k |a_0|)``.  The relative parts are
terms of ``R`` (the sag term ``<= R`` too; ``kb^ + k1b0`` is the whole sum
``sum k |b|``, the subtracted part computed alike), so together ``<= (n_c +
d + 22) u R <= (n_c + d + 22) u S_e`` where proved (item 5's premise); the
constant term's part ``r_w gamma_{n_c} sum_k k (|a_0| + |g| |b_0|) <=
0.0123 m n_c u S_e``; ``rnd``'s own sum is ``(1 - 2 n_c u)`` of its value (1
more).  So a gain path needs ``117 + 3d + (90 + 0.03d) m + (0.11 + 0.0004d)
m^2`` (items 1-6) ``+ 2 E + n_c (1 + 0.0123 m) + d + 23 <= 64 (1 + m)^2``
(the delay arc ``82 m`` more, item 10; the real route the same without
``2 E`` and ``b_row``'s ``d + 22``: :func:`analysis.robust_inner._allowance_derived`
with ``n_alpha``).  At ``m = 1`` no path is covered (``>= 332`` against
256), at ``m = 2`` no delay arc (``>= 611`` against 576): :func:`_route_derived`
checks each family and path, and :func:`certify_arc` proves nothing (the
margin NOT proved, the reason in its ``why``) where it fails.  The package's
families are inside (the allowance over the delay arc's sum): the tick-rate
path (``K = 48, d <= 2, n_alpha <= 3``) 16x; the lifted path's three arm
axes (``K`` 25-49, ``n_alpha = 286``) 2.8-4.9x; with the human gain as a
fourth axis (``n_alpha = 1001``, ``K`` 34-79 over the delays) 1.36-2.35x; the
cone's at least 11x.  tests/test_gain_path_rounding.py checks items 7-10
against mpmath and exact rationals on the code's rows, and this sum.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .robust_bnb import (
    _BATCH,
    _MAX_CELLS,
    _cell_parts,
    _inner,
    _refine,
    _sign_changes,
)
from .robust_inner import _allowance_derived, _rounding_terms

__all__ = []

#: Relative width of a certified bracket (lower bound = upper * (1 - rtol)).
_RTOL = 1e-3

#: Most bracket rounds (each: one branch and bound).
_ROUNDS = 6

#: Frequencies of the point-margin search on [0, pi].
_W_POINTS = 2048

#: Bounds of a gain path's rounding (module docstring, items 7-10), in
#: units ``u |g|`` (arcs) and ``u |g| hi`` (the sector).
_E_PHASE, _E_DELAY, _E_DELAY_CAPPED, _E_SECTOR = 45.0, 221.0, 56.0, 29.0

#: Largest disk margin bracketed (the disc of gains of ``alpha -> 2`` is a
#: half-plane; :func:`analysis.margins` caps the margin at 2).
_DISK_MAX = 1.9


class _Arc:
    """A path of complex gains ``g e^{j t}`` over a parameter ``t`` per row:
    ``t = -theta`` (the cells' frame conjugates, see :func:`_point_margins`)."""

    def __init__(self, g, lo, hi_of_w, slope=0.0, e_path=_E_PHASE):
        self.g, self.lo, self.hi_of_w, self.slope = float(g), lo, hi_of_w, float(slope)
        #: the rounding bound of items 7-10 (units ``u |g|``), and the gain
        #: scale it multiplies
        self.e_path, self.scale = float(e_path), abs(self.g)

    def init(self, w, rw):
        return np.full(w.shape, self.lo), self.hi_of_w(w + rw)

    def ends(self, t1, t2, w, rw):
        g, ag = self.g, abs(self.g)
        dth = t2 - t1
        sag = np.where(dth < math.pi, ag * (1.0 - np.cos(0.5 * dth)), 2.0 * ag)
        return g * np.exp(1j * t1), g * np.exp(1j * t2), sag

    def clip(self, w, rw, t1, t2):
        t2 = np.minimum(t2, self.hi_of_w(w + rw))
        return t1, t2, t1 <= t2

    def w_first(self, w, rw, t1, t2):
        """``(active, first)``: rows whose arc ends at the frequency's
        limit (no give-up for them: splitting moves that end), and those of
        them whose arc is shorter than the limit's change over the row
        (split in frequency first: the lower half's end moves down)."""
        if self.slope == 0.0:
            none = np.zeros(w.shape, dtype=bool)
            return none, none
        end = self.hi_of_w(w + rw)
        active = (t2 >= end * (1 - 1e-12)) & (end < 2 * math.pi)
        return active, active & (t2 - t1 <= 2 * rw * self.slope)


class _Sector:
    """The disc of gains ``g f``, ``f`` in the balanced disk of radius
    ``alpha`` (``f = (1 + d/2)/(1 - d/2)``, ``|d| <= alpha < 2``: the disc
    with diameter ``[(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]``,
    centre ``c``, radius ``r``), cut into angular sectors ``t`` in ``[t1,
    t2]`` (the rows' gain parameter): a sector lies in the triangle of the
    gains ``g c``, ``g (c + r e^{j t1})``, ``g (c + r e^{j t2})`` plus a disc
    of radius ``g r (1 - cos((t2 - t1)/2))`` (``g r`` when ``t2 - t1 >=
    pi``: every point of the disc is within ``r`` of its centre).  Splitting
    a sector halves its angle, so the sag falls as the square of the angle
    (the fixed disc ``g r |b|`` of the first attempt did not fall at all).
    The disc is symmetric about the real axis, so the cells' conjugate
    frame does not matter."""

    def __init__(self, g, alpha):
        lo, hi = (2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha)
        self.c, self.r, self.g = 0.5 * (lo + hi), 0.5 * (hi - lo), float(g)
        self.e_path, self.scale = _E_SECTOR, abs(self.g) * (self.c + self.r)

    def init(self, w, rw):
        return np.zeros(w.shape), np.full(w.shape, 2 * math.pi)

    def ends(self, t1, t2, w, rw):
        g, c, r, ag = self.g, self.c, self.r, abs(self.g)
        dth = t2 - t1
        sag = np.where(dth < math.pi, ag * r * (1.0 - np.cos(0.5 * dth)), ag * r)
        return (g * (c + r * np.exp(1j * t1)), g * (c + r * np.exp(1j * t2)),
                np.full(w.shape, g * c, dtype=complex), sag)

    def clip(self, w, rw, t1, t2):
        return t1, t2, np.ones(w.shape, dtype=bool)

    def w_first(self, w, rw, t1, t2):
        none = np.zeros(w.shape, dtype=bool)
        return none, none


def _on_circle(fam, u):
    """The family's full coefficients ``a, b`` (P, K) at the operators ``u``
    (P, d), the exponents ``k`` (K,), the grid ``w`` of :data:`_W_POINTS` + 1
    frequencies on ``[0, pi]`` (rad per sample) and ``A, B`` (P, W): the sums
    ``sum_k a_k e^{jkw}`` (``b`` likewise) on that grid."""
    a, b = fam.at_full(np.atleast_2d(u))
    k = np.arange(a.shape[1])
    w = np.linspace(0.0, math.pi, _W_POINTS + 1)
    E = np.exp(1j * np.outer(w, k))
    return a, b, k, w, a @ E.T, b @ E.T


def _point_disk(fam, u, g):
    """Balanced disk margin of the operators ``u`` (P, d) at gain ``g`` (the
    definition of :func:`analysis.margins`: ``alpha = 1 / max_w |(1 - L) /
    (2 (1 + L))|``, ``L = g b / a``, capped at 2), on a grid of
    :data:`_W_POINTS` frequencies with the peak refined by golden-section
    steps.  A grid peak is at most the true one, so the value is at least
    the operator's margin: the counterexample search only (never a proof)."""
    a, b, k, w, A, B = _on_circle(fam, u)
    P = a.shape[0]
    with np.errstate(all="ignore"):
        dev = np.abs((A - g * B) / (2 * (A + g * B)))
    dev = np.where(np.isfinite(dev), dev, np.inf)
    j = np.argmax(dev, axis=1)
    lo = w[np.maximum(j - 1, 0)]
    hi = w[np.minimum(j + 1, w.size - 1)]

    def dev_at(x):
        Ex = np.exp(1j * np.outer(x, k))
        Ax, Bx = (a * Ex).sum(1), (b * Ex).sum(1)
        with np.errstate(all="ignore"):
            return np.abs((Ax - g * Bx) / (2 * (Ax + g * Bx)))

    r = (math.sqrt(5) - 1) / 2
    for _ in range(40):
        x1, x2 = hi - r * (hi - lo), lo + r * (hi - lo)
        left = dev_at(x1) > dev_at(x2)
        hi, lo = np.where(left, x2, hi), np.where(left, lo, x1)
    peak = np.maximum(dev[np.arange(P), j], dev_at(0.5 * (lo + hi)))
    with np.errstate(divide="ignore"):
        return np.minimum(1.0 / peak, 2.0)


def _phase_arc(g, phi):
    """``|theta| <= phi`` (rad) at every frequency."""
    return _Arc(g, -float(phi), lambda w: np.full(np.shape(w), float(phi)))


def _delay_arc(g, samples):
    """``t = -theta`` in ``[0, w tau/dt]`` (capped at ``2 pi``): delays up
    to ``samples`` loop periods (``>= 0``: ``hi_of_w`` must not decrease,
    item 10)."""
    samples = float(samples)
    if not 0.0 <= samples < math.inf:
        raise ValueError(f"samples must be finite and >= 0 loop periods, got {samples!r}")
    # item 10: the top frequency gap adds 164.1 u unless hi is capped on it
    e = _E_DELAY_CAPPED if samples * (math.pi - 1e-13) >= 2 * math.pi else _E_DELAY
    return _Arc(g, 0.0, lambda w: np.minimum(np.asarray(w) * samples, 2 * math.pi),
                slope=samples, e_path=e)


def _route_derived(fam, arc):
    """``(True, "")`` where items 1-10 (module docstring) are covered by the
    allowance of :func:`analysis.robust_inner._cell_parts` for the family
    ``fam`` on the gain path ``arc``; else ``(False, why)``."""
    K, d, n_alpha = len(fam.k), fam.d, fam.Ca.shape[0]
    m = K - 1
    if not _allowance_derived(K, d):
        return False, f"the evaluation's allowance is not derived for K={K}, d={d}"
    items, sums = _rounding_terms(K, d, n_alpha)
    need = items + 2 * arc.e_path + sums + d + 23
    if getattr(arc, "slope", 0.0):   # item 10: gaps go to the row above (item 6 twice)
        need += 82 * m
    if need > 64 * K * K:
        return False, (f"the gain path's rounding (items 7-10) is not covered for K={K}, "
                       f"d={d}, {n_alpha} terms: {need:.0f} u S against {64 * K * K}")
    if isinstance(arc, _Sector) and arc.e_path * arc.scale > 16 * K * K:
        return False, (f"the sector's rounding is not covered at |g| hi = {arc.scale:.4g} "
                       f"(K={K}: at most {16 * K * K / arc.e_path:.4g})")
    return True, ""


def _point_margins(fam, u, g, dt):
    """Phase margin (deg, smallest ``|.|`` over the crossovers) and delay
    margin (s) of the operators ``u`` (P, d) at gain ``g``, from the
    family's full coefficients.

    The cells evaluate ``sum_k c_k e^{jkw}`` of the descending
    coefficients, ``conj(e^{-jnw} p(e^{jw}))`` for real ``c``: so the loop
    is ``L = conj(g B / A)`` there (a rotation ``e^{j theta}`` of ``p``
    is ``e^{-j theta}`` in that frame).  Crossovers where ``|A| - g|B|``
    changes sign on a grid, refined by bisection; a crossover that only
    touches is missed (a lost counterexample, never a false proof)."""
    a, b, k, w, A, B = _on_circle(fam, u)
    P = a.shape[0]
    def h_at(rows, mid):
        Em = np.exp(1j * np.outer(mid, k))
        return np.abs((a[rows] * Em).sum(1)) - g * np.abs((b[rows] * Em).sum(1))

    pi_, lo, hi = _sign_changes(np.abs(A) - g * np.abs(B), w, h_at, 50)
    wc = 0.5 * (lo + hi)
    Em = np.exp(1j * np.outer(wc, k))
    L = np.conj(g * (b[pi_] * Em).sum(1) / (a[pi_] * Em).sum(1))
    pm_all = np.degrees(np.angle(-L))
    lag = np.mod(np.radians(pm_all), 2 * math.pi)
    with np.errstate(divide="ignore"):
        dm_all = np.where(wc > 0, lag / (wc / dt), np.inf)
    pm = np.full(P, np.inf)
    dm = np.full(P, np.inf)
    np.minimum.at(pm, pi_, np.abs(pm_all))
    np.minimum.at(dm, pi_, dm_all)
    return pm, dm


def certify_arc(fam, arc, margin_of, bound):
    """Zero exclusion of ``a + g e^{j theta} b`` over the arc and the box.

    ``margin_of(u)`` the point margins of operators (P, d) (the
    counterexample test: a margin below ``bound`` is one).  Returns
    ``dict(certified, undecided, cells, counter, why)``: ``counter`` None or
    ``(u, margin)`` of an operator whose margin is below ``bound``; ``why``
    non-empty where the family and path are outside the derived rounding
    (:func:`_route_derived`: no cell is run, the whole box undecided)."""
    d = fam.d
    todo_lo, todo_hi = np.full((1, d), -1.0), np.full((1, d), 1.0)
    undecided, n_cells = [], 0
    derived, why = _route_derived(fam, arc)
    if not derived:   # the rounding allowance does not cover it: nothing proved
        todo_lo = todo_lo[:0]
        undecided.append((np.full(d, -1.0), np.full(d, 1.0)))
    while todo_lo.shape[0]:
        take = min(_BATCH, todo_lo.shape[0])
        clo, chi = todo_lo[:take], todo_hi[:take]
        todo_lo, todo_hi = todo_lo[take:], todo_hi[take:]
        n_cells += take
        Ta, Tb, ea, eb = fam.sub(clo, chi)
        ok, score = _inner(_cell_parts(Ta, Tb, ea, eb, d, fam.k), None, None, fam.k,
                           gain=arc)
        bad = np.nonzero(~ok)[0]
        if bad.size:
            ctr = 0.5 * (clo[bad] + chi[bad])
            vals = margin_of(ctr)
            j = int(np.argmin(vals))
            if vals[j] < bound:
                return dict(certified=False, undecided=[], cells=n_cells,
                            counter=(ctr[j], float(vals[j])))
        new_lo, new_hi = [], []
        for i in bad:   # aspect 16: keep the cells' aspect bounded
            _refine(clo[i], chi[i], score[i], n_cells + todo_lo.shape[0] > _MAX_CELLS,
                    undecided, new_lo, new_hi, aspect=16)
        if new_lo:
            todo_lo = np.concatenate([todo_lo, np.array(new_lo)])
            todo_hi = np.concatenate([todo_hi, np.array(new_hi)])
    boxes = [{a: (float(fam._phys(i, l[i])), float(fam._phys(i, h[i])))
              for i, a in enumerate(fam.axes)} for l, h in undecided]
    return dict(certified=not undecided, undecided=boxes, cells=n_cells, counter=None,
                why=why)


def _descend(margin_of, u, val, iters=10):
    """Coordinate search for a smaller margin from the operator ``u``."""
    step = 0.25
    d = u.size
    while step > 1e-3 and iters:
        iters -= 1
        trial = []
        for i in range(d):
            for s in (-step, step):
                x = u.copy()
                x[i] = np.clip(x[i] + s, -1.0, 1.0)
                trial.append(x)
        trial = np.array(trial)
        v = margin_of(trial)
        j = int(np.argmin(v))
        if v[j] < val:
            u, val = trial[j], float(v[j])
        else:
            step *= 0.5
    return u, val


def worst_margins(fam, k_d, dt, *, which=("phase", "delay"), rtol=_RTOL):
    """Certified brackets of the worst phase and delay margins over the box.

    Parameters
    ----------
    fam : analysis.robust_bnb._Family
        The checked family of the loop over the box (one delay value).
    k_d : float
        The design's gain; every operator of the box must be stable there
        (the caller holds that proof: the certified robust set).
    dt : float
        The loop's sample period (s; the frame period of a lifted loop).
    which : tuple of {"phase", "delay", "disk"}
    rtol : float
        Relative width of a certified bracket.

    Returns
    -------
    dict
        Per margin ``{"lower", "upper", "operator", "certified", "cells",
        "undecided", "why"}``: ``upper`` the smallest margin found (attained
        by ``operator``, a real one), ``lower`` the certified bound (None when
        not certified); phase in degrees, delay in seconds; ``inf`` when no
        operator has a gain crossover (certified by the full circle);
        ``why`` non-empty where the family and path are outside the derived
        rounding (:func:`_route_derived`: nothing was run, so nothing is
        proved), else ``""``.
    """
    g = k_d / (1.0 - k_d)
    d = fam.d
    n = 5 if d <= 2 else 3
    grid = np.array(list(itertools.product(*[np.linspace(-1, 1, n)] * d)))
    out = {}
    for key in which:
        col = 0 if key == "phase" else 1

        def margin_of(u, col=col, key=key):
            if key == "disk":
                return _point_disk(fam, u, g)
            return _point_margins(fam, u, g, dt)[col]

        vals = margin_of(grid)
        j = int(np.argmin(vals))
        u, upper = grid[j], float(vals[j])
        if math.isfinite(upper):
            u, upper = _descend(margin_of, u, upper)
        cells, res = 0, None
        for _ in range(_ROUNDS):
            if key == "disk":   # the disc of gains of the balanced disk margin
                lower = min(upper, _DISK_MAX) * (1.0 - rtol)
                arc = _Sector(g, lower)
            elif math.isfinite(upper):
                lower = upper * (1.0 - rtol)
                arc = (_phase_arc(g, math.radians(lower)) if key == "phase"
                       else _delay_arc(g, lower / dt))
            else:  # no crossover found: the full circle
                lower = math.inf
                arc = _phase_arc(g, math.pi)
            res = certify_arc(fam, arc, margin_of, lower)
            cells += res["cells"]
            if res["counter"] is None:
                break
            u, upper = _descend(margin_of, *res["counter"])
        proved = bool(res is not None and res["certified"] and res["counter"] is None)
        out[key] = dict(lower=lower if proved else None, upper=upper,
                        operator=fam.operator(u), certified=proved, cells=cells,
                        undecided=[] if res is None else res["undecided"],
                        why="" if proved or res is None else res.get("why", ""))
    return out


def worst_margins_common(fams, k_d, dt, *, which=("phase", "delay"), rtol=_RTOL):
    """:func:`worst_margins` over several families (one per enumerated human
    delay) at once: one bracket for the worst over all of them.

    The smallest point margin of every family's grid (and its descent) is
    the upper end; the family that has it gets the full bracket of
    :func:`worst_margins`; every other family is then only asked to exclude
    the arc of that bracket's lower bound (few cells where its own margins
    are larger).  A counterexample of another family (a margin below the
    bound) makes that family the binding one and the bracket is redone
    (at most :data:`_ROUNDS` times).  Returns the dict of
    :func:`worst_margins` with ``"family"``, the index of the family that
    attains ``upper``, per margin."""
    g = k_d / (1.0 - k_d)
    out = {}
    for key in which:
        col = 0 if key == "phase" else 1
        ups = []
        for fam in fams:
            n = 5 if fam.d <= 2 else 3
            grid = np.array(list(itertools.product(*[np.linspace(-1, 1, n)] * fam.d)))
            vals = (_point_disk(fam, grid, g) if key == "disk"
                    else _point_margins(fam, grid, g, dt)[col])
            ups.append(float(np.min(vals)))
        order = list(np.argsort(ups))
        best = order[0]
        cells, res, done = 0, None, False
        for _ in range(_ROUNDS):
            r = worst_margins(fams[best], k_d, dt, which=(key,), rtol=rtol)[key]
            cells += r["cells"]
            res = dict(r, family=int(best))
            if not r["certified"]:
                break
            lower = r["lower"]
            counter = None
            for j in order:
                if j == best:
                    continue
                fam = fams[j]

                def margin_of(u, fam=fam):
                    if key == "disk":
                        return _point_disk(fam, u, g)
                    return _point_margins(fam, u, g, dt)[col]

                if key == "disk":
                    arc = _Sector(g, lower)
                elif math.isfinite(lower):
                    arc = (_phase_arc(g, math.radians(lower)) if key == "phase"
                           else _delay_arc(g, lower / dt))
                else:
                    arc = _phase_arc(g, math.pi)
                c = certify_arc(fam, arc, margin_of, lower)
                cells += c["cells"]
                if c["counter"] is not None:
                    counter, found = j, c["counter"]
                    break
                if not c["certified"]:
                    res = dict(res, lower=None, certified=False, undecided=c["undecided"],
                               why=c.get("why", ""))
                    done = True
                    break
            if done or counter is None:
                break
            best = counter
        else:   # the rounds ran out with a family below the last bound: nothing proved
            if counter is not None:
                res = dict(res, lower=None, certified=False, family=int(counter),
                           upper=float(found[1]), operator=fams[counter].operator(found[0]))
        res["cells"] = cells
        out[key] = res
    return out
