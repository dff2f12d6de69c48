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
)

__all__ = []

#: Relative width of a certified bracket (lower bound = upper * (1 - rtol)).
_RTOL = 1e-3

#: Most bracket rounds (each: one branch and bound).
_ROUNDS = 6

#: Frequencies of the point-margin search on [0, pi].
_W_POINTS = 2048

#: Largest disk margin bracketed (the disc of gains of ``alpha -> 2`` is a
#: half-plane; :func:`analysis.margins` caps the margin at 2).
_DISK_MAX = 1.9


class _Arc:
    """A path of complex gains ``g e^{j t}`` over a parameter ``t`` per row:
    ``t = -theta`` (the cells' frame conjugates, see :func:`_point_margins`)."""

    def __init__(self, g, lo, hi_of_w, slope=0.0):
        self.g, self.lo, self.hi_of_w, self.slope = float(g), lo, hi_of_w, float(slope)

    def init(self, w, rw):
        return np.full(w.shape, self.lo), self.hi_of_w(w + rw)

    def ends(self, t1, t2, w, rw):
        g = self.g
        dth = t2 - t1
        sag = np.where(dth < math.pi, g * (1.0 - np.cos(0.5 * dth)), 2.0 * g)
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

    def init(self, w, rw):
        return np.zeros(w.shape), np.full(w.shape, 2 * math.pi)

    def ends(self, t1, t2, w, rw):
        g, c, r = self.g, self.c, self.r
        dth = t2 - t1
        sag = np.where(dth < math.pi, g * r * (1.0 - np.cos(0.5 * dth)), g * r)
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
    to ``samples`` loop periods."""
    return _Arc(g, 0.0, lambda w: np.minimum(np.asarray(w) * float(samples), 2 * math.pi),
                slope=samples)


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
    h = np.abs(A) - g * np.abs(B)
    pi_, ii = np.nonzero(np.sign(h[:, :-1]) * np.sign(h[:, 1:]) < 0)
    lo, hi = w[ii], w[ii + 1]
    hlo = h[pi_, ii]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        Em = np.exp(1j * np.outer(mid, k))
        hm = np.abs((a[pi_] * Em).sum(1)) - g * np.abs((b[pi_] * Em).sum(1))
        same = (hm > 0) == (hlo > 0)
        lo, hlo, hi = np.where(same, mid, lo), np.where(same, hm, hlo), np.where(same, hi, mid)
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
    ``dict(certified, undecided, cells, counter)``: ``counter`` None or
    ``(u, margin)`` of an operator whose margin is below ``bound``."""
    d = fam.d
    todo_lo, todo_hi = np.full((1, d), -1.0), np.full((1, d), 1.0)
    undecided, n_cells = [], 0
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
    return dict(certified=not undecided, undecided=boxes, cells=n_cells, counter=None)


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
        "undecided"}``: ``upper`` the smallest margin found (attained by
        ``operator``, a real one), ``lower`` the certified bound (None when
        not certified); phase in degrees, delay in seconds; ``inf`` when no
        operator has a gain crossover (certified by the full circle).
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
                        undecided=[] if res is None else res["undecided"])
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
                    res = dict(res, lower=None, certified=False, undecided=c["undecided"])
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
