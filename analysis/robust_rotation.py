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
    _MIN_CELL,
    _cell_parts,
    _inner,
)

__all__ = []

#: Relative width of a certified bracket (lower bound = upper * (1 - rtol)).
_RTOL = 1e-3

#: Most bracket rounds (each: one branch and bound).
_ROUNDS = 6

#: Frequencies of the point-margin search on [0, pi].
_W_POINTS = 2048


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
    a, b = fam.at_full(np.atleast_2d(u))
    P, K = a.shape
    k = np.arange(K)
    w = np.linspace(0.0, math.pi, _W_POINTS + 1)
    E = np.exp(1j * np.outer(w, k))
    A, B = a @ E.T, b @ E.T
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
        for i in bad:
            if np.max(chi[i] - clo[i]) <= _MIN_CELL or n_cells + todo_lo.shape[0] > _MAX_CELLS:
                undecided.append((clo[i].copy(), chi[i].copy()))
                continue
            width = chi[i] - clo[i]
            ax = int(np.argmax(score[i]))
            if width[ax] < width.max() / 16:   # keep the cells' aspect bounded
                ax = int(np.argmax(width))
            mid = 0.5 * (clo[i, ax] + chi[i, ax])
            l1, h1, l2, h2 = clo[i].copy(), chi[i].copy(), clo[i].copy(), chi[i].copy()
            h1[ax] = l2[ax] = mid
            new_lo += [l1, l2]
            new_hi += [h1, h2]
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
    which : tuple of {"phase", "delay"}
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

        def margin_of(u, col=col):
            return _point_margins(fam, u, g, dt)[col]

        vals = margin_of(grid)
        j = int(np.argmin(vals))
        u, upper = grid[j], float(vals[j])
        if math.isfinite(upper):
            u, upper = _descend(margin_of, u, upper)
        cells, res = 0, None
        for _ in range(_ROUNDS):
            if math.isfinite(upper):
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
