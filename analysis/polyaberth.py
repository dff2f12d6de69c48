r"""The node roots of the one-parameter table route (:mod:`analysis.polytable`).

Roots of the family's core polynomial at the table's nodes
(:func:`_family_roots`): companion eigenvalues of the exactly scaled
polynomial (:func:`_scaled_roots`), or the Aberth-Ehrlich iteration
(:func:`_aberth`; on the outer roots only above core degree
``_OUTER_MIN_DEGREE``, :func:`_aberth_outer`) from the roots at the nearest
known node, then from the nearest on the other side
(:func:`_roots_from_known`).  Warm starts and
separating radii only: nothing is concluded from them (the certificates are
the counts of :mod:`analysis.polytable`).

Reference: O. Aberth, Math. Comp. 27 (1973) 339-344.
"""

from __future__ import annotations

import numpy as np

from .polystab import _companion_roots, _p_and_dp

__all__ = []


def _family_roots(fam, b, start=None, other=None):
    """Roots of the family's core polynomial at parameters ``b``.

    Companion eigenvalues (:func:`_scaled_roots`), or (``start``: the roots
    at the nearest known parameter) :func:`_aberth` from them (from core
    degree ``_OUTER_MIN_DEGREE`` on :func:`_aberth_outer`, the outer roots
    only); the rows that do not converge take :func:`_aberth` (every root)
    from ``other`` (the roots at the nearest known parameter on the other
    side, rows of NaN where there is none: a real dominant pair that turns
    complex between the two, which
    Aberth's iteration from the conjugate pair does not reach, its iterates
    staying conjugate), then companion eigenvalues.  Warm starts and
    separating radii of the table only; nothing is concluded from them (the
    certificates are the counts).

    Measured on the README path/human table (degree 47): the other side
    decides 9 of the 10 rows that did not converge, ~0.7 ms a call against
    ~0.3 ms a row of companion eigenvalues; starting both sides at once where
    the neighbours' dominant roots differ in kind cost more (twice the rows
    of a refined interval: 5.1 against 2.4 ms)."""
    cvals = fam["c0"][None, :] + b[:, None] * fam["r"][None, :]
    if start is None or fam["nd"] < _ABERTH_MIN_DEGREE:
        return _scaled_roots(cvals, fam["cols"], fam["nd"])
    if fam["nd"] >= _OUTER_MIN_DEGREE:  # the outer roots (what the table uses)
        z, conv = _aberth_outer(cvals, fam["exps"], start)
    else:
        z, conv = _aberth(cvals, fam["exps"], start)
    bad = np.flatnonzero(~conv)
    if bad.size > _RETRY_MIN_ROWS and other is not None:
        has = np.isfinite(other[bad, 0])
        retry = bad[has]
        if retry.size:
            z2, conv2 = _aberth(cvals[retry], fam["exps"], other[retry])
            z[retry[conv2]] = z2[conv2]
            bad = np.concatenate([bad[~has], retry[~conv2]])
    if bad.size:
        z[bad] = _scaled_roots(cvals[bad], fam["cols"], fam["nd"])
    return z


def _two_sides(uf, ku):
    """Per point of ``uf``: the index of the nearest of ``ku`` and of the
    nearest on its other side (-1 where there is none)."""
    d = uf[:, None] - ku[None, :]
    near = np.abs(d).argmin(axis=1)
    left = d[np.arange(uf.size), near] > 0  # the nearest lies to the left
    other = np.where(left[:, None], np.where(d < 0, -d, np.inf),
                     np.where(d > 0, d, np.inf))
    far = other.argmin(axis=1)
    far[~np.isfinite(other[np.arange(uf.size), far])] = -1
    return near, far


def _roots_from_known(fam, uf, bf, ku, kz):
    """:func:`_family_roots` at ``(uf, bf)`` from the known nodes ``ku``
    (roots ``kz``): the nearest, then the nearest on the other side."""
    near, far = _two_sides(uf, ku)
    other = kz[np.maximum(far, 0)]
    other[far < 0] = np.nan
    return _family_roots(fam, bf, kz[near], other)


def _scaled_roots(cvals, cols, nd):
    """:func:`_companion_roots` of ``p(s w) / s**nd``, times ``s``.

    ``s = 2**k`` (an exact scaling) with ``k`` the rounded ``log2`` of the
    geometric mean of the nonzero roots' moduli (``|c_last|**(1 / (nd -
    e_last))``, ``e_last`` the lowest exponent).  The long human delay lines
    have coefficients from 1 down to 1e-30 (``s`` about 0.23): their companion
    matrices, unscaled, gave the dominant root's modulus to 5e-5 and the
    inner roots to 0.05 (against 50-digit mpmath ``polyroots``); scaled,
    every root to 2e-15, in 0.65 of the time (LAPACK's balancing converges
    at once).  Rows whose scaled coefficients are not finite keep ``s = 1``;
    below degree ``_ABERTH_MIN_DEGREE`` (the perfect users' loops, degree
    2-11, coefficients of one scale) the companion matrices are not scaled.
    """
    exps = nd - cols
    span = nd - int(exps[-1])
    if span <= 0 or nd < _ABERTH_MIN_DEGREE:  # small matrices: LAPACK's balancing
        return _companion_roots(cvals, cols, nd)
    with np.errstate(all="ignore"):
        k = np.rint(np.log2(np.abs(cvals[:, -1])) * (1.0 / span))
        k[~np.isfinite(k)] = 0.0
        s = np.exp2(k)
        sc = cvals * s[:, None] ** (exps[None, :] - nd).astype(float)
        bad = ~np.all(np.isfinite(sc), axis=1)
    if bad.any():
        s[bad] = 1.0
        sc[bad] = cvals[bad]
    return _companion_roots(sc, cols, nd) * s[:, None]


#: Iterations of :func:`_aberth`, and its convergence test (relative step).
#: The README path/human table's nodes converge in 3-5 (91 of 101); the
#: others do not in 8 either (a conjugate start of a real pair) and take the
#: other side's start or companion roots.
_ABERTH_ITER = 6
_ABERTH_TOL = 1e-13
_ABERTH_TOP = 3

#: Fewest rows left that take the other side's start (:func:`_family_roots`);
#: fewer take companion roots at once.  Its call costs about as much as 2
#: rows of companion roots (numpy's per-call cost: ~0.8 ms for 2 rows of
#: the 47-state loop, 6 iterations, against ~0.38 ms a row, load ~6): on
#: the README path/human table both rows the nearest node leaves (where its
#: dominant pair turns complex, 8 nodes from the other side's) took
#: companion roots after it anyway.
_RETRY_MIN_ROWS = 2

#: Relative width of a tie with the last of the ``_ABERTH_TOP`` outer moduli.
_TIE = 1e-9

#: Smallest degree that takes Aberth's iteration (below it the companion
#: eigenvalues of the small matrices are cheaper).
_ABERTH_MIN_DEGREE = 12


def _reciprocal_sums(z):
    r"""``s_i = sum_{j != i} 1 / (z_i - z_j)`` of every row of ``z`` (m, n).

    In real arithmetic: with ``G_ij = 1 / |z_i - z_j|^2`` (``G_ii = 0``),
    ``s_i = conj(z_i) sum_j G_ij - sum_j G_ij conj(z_j)``, the sums one
    batched real product ``G [Re z, Im z, 1]`` (numpy's complex reciprocal
    of the ``n^2`` differences is not vectorized: about 2.2 times the cost
    at ``n = 47``).  The differences are formed directly, so ``G`` is
    accurate; the two sums cancel by about ``|z_i| / min_j |z_i - z_j|``, a
    relative error of ``s`` far below what Aberth's step needs (it only
    sets the speed of convergence, not its limit: ``p(z) = 0``)."""
    m, n = z.shape
    zr = np.ascontiguousarray(z.real)
    zi = np.ascontiguousarray(z.imag)
    g = zr[:, :, None] - zr[:, None, :]
    di = zi[:, :, None] - zi[:, None, :]
    g *= g
    di *= di
    g += di
    g.reshape(m, n * n)[:, ::n + 1] = np.inf  # the diagonal: G_ii = 0
    np.divide(1.0, g, out=g)
    v = np.empty((m, n, 3))
    v[..., 0], v[..., 1], v[..., 2] = zr, zi, 1.0
    gv = np.matmul(g, v)
    g1 = gv[..., 2]
    out = np.empty((m, n), dtype=complex)
    out.real = zr * g1 - gv[..., 0]
    out.imag = gv[..., 1] - zi * g1
    return out


def _top_converged(az, corr, w, top_k, znew):
    """Rows of an Aberth step whose ``top_k`` outermost roots (moduli ``az``
    of the iterates before the step) moved by less than ``_ABERTH_TOL`` of
    their modulus (the larger of the correction ``corr`` and the Newton step
    ``w``), no other iterated root reaching them with its step, and every new
    iterate ``znew`` finite.

    The outer roots are the table's dominant data (clusters of small roots
    of these delay lines wander at the rounding level of their tiny
    coefficients).  A root within ``_TIE`` of the last top modulus is a top
    root too: a conjugate pair there, whose iterates' moduli differ in the
    last bits, would else leave one of its two below the other and never
    pass.  The Newton step counts as a root's step: an inner start of an
    outer root moves by about its distance to it."""
    top = az >= np.sort(az, axis=1)[:, -top_k, None] * (1.0 - _TIE)
    ac = np.maximum(np.abs(corr), np.abs(w))
    thr = np.where(top, az, np.inf).min(axis=1, keepdims=True)
    return (np.all(np.where(top, ac <= _ABERTH_TOL * az, az + ac < thr * (1.0 - 1e-9)),
                   axis=1)
            & np.all(np.isfinite(znew), axis=1))


def _aberth(cvals, exps, z):
    """Aberth-Ehrlich iteration on all roots of monic sparse polynomials
    (``cvals`` (m, t) at descending ``exps``) from the starts ``z`` (m, nd);
    returns ``(z, converged)``: converged rows took a last step below
    ``_ABERTH_TOL`` times the root's modulus for the ``_ABERTH_TOP``
    outermost roots (the others finite)."""
    z = np.array(z, dtype=complex)
    m, nd = z.shape
    conv = np.zeros(m, dtype=bool)
    live = np.arange(m)
    with np.errstate(all="ignore"):
        for _ in range(_ABERTH_ITER):
            zl = z[live]
            p, dp = _p_and_dp(zl, cvals[live], exps)
            w = p / dp
            corr = w / (1.0 - w * _reciprocal_sums(zl))
            z[live] = zl - corr
            # the outer roots (the table's dominant data) to _ABERTH_TOL of
            # their own modulus (clusters of small roots of these delay lines
            # wander at the rounding level of their tiny coefficients)
            done = _top_converged(np.abs(zl), corr, w, min(_ABERTH_TOP, nd), z[live])
            conv[live[done]] = True
            live = live[~done]
            if not live.size:
                break
    return z, conv


#: Roots :func:`_aberth_outer` iterates on (the outermost of the start), and
#: the smallest degree that takes it instead of :func:`_aberth` (below it
#: the inner roots are few and the full iteration costs little more).
_OUTER_ROOTS = 8
_OUTER_MIN_DEGREE = 24


def _aberth_outer(cvals, exps, z):
    r""":func:`_aberth` on the ``_OUTER_ROOTS`` outermost roots of the start
    only; the other roots of the start stay fixed during the iteration (they
    enter each outer root's correction ``sum_j 1 / (z_i - z_j)`` as they are)
    and take one Newton step at the end.  Returns ``(z, converged)``, the
    roots of each row in the start's order of decreasing modulus.

    What the table's nodes use of their roots: the dominant root or pair and
    its kind, the next moduli (separating radii), and starts for the next
    nodes; nothing is concluded from them (the certificates are the counts,
    :func:`analysis.polytable._certify_intervals`).  Aberth's correction with
    inexact fixed roots still has every root of ``p`` as a fixed point (``p =
    0`` there; the correction is Newton's step on ``p / prod_j (z - z_j)``,
    a function with the same simple root), so the outer roots converge as
    before; the inner ones are a warm start's quality (one Newton step from
    the neighbouring node's, whose roots move little: the delay line's ring).
    A row is converged as :func:`_aberth` has it (the ``_ABERTH_TOP``
    outermost to ``_ABERTH_TOL`` of their modulus, no other iterated root
    reaching them by its step), and where no fixed root reaches them by its
    final Newton step (``|z_j| + |p/p'| < min`` of the top moduli: a root of
    the start's inner part that grew past the outer ones is not converged).

    Measured on the README path/human table (degree 47): from companion
    roots every 8th node, the same 53 of 56 rows converged as with every
    root iterated, the dominant roots and separating radii within 4.4e-16 of
    its; the call 2.3 -> 1.0 ms (load ~3).  With companion roots every 16th
    node (``polytable._STRIDES``) the table took 9.5-10.0 -> 6.2-6.9 ms
    (load 6, alternating processes, min of 40).  On random delay lines the
    next modulus (the separating radii's input; the counts certify them) was
    within 6e-4 of the companion eigenvalues' on converged rows.  A row whose
    top moduli are one ring of near-equal moduli (a delay line without a
    dominant root) is refused more often than by :func:`_aberth` (its fixed
    ring roots fail the final check): it takes the other side's start, then
    companion roots."""
    z = np.array(z, dtype=complex)
    m, nd = z.shape
    K = _OUTER_ROOTS
    z = np.take_along_axis(z, np.argsort(-np.abs(z), axis=1), axis=1)
    conv = np.zeros(m, dtype=bool)
    live = np.arange(m)
    diag = np.arange(K)
    top_k = min(_ABERTH_TOP, K)
    with np.errstate(all="ignore"):
        for _ in range(_ABERTH_ITER):
            zl = z[live]
            zo = zl[:, :K]
            p, dp = _p_and_dp(zo, cvals[live], exps)
            w = p / dp
            d = zo[:, :, None] - zl[:, None, :]  # (rows, K, nd): z_i - z_j
            d[:, diag, diag] = np.inf  # j = i: no term
            corr = w / (1.0 - w * (1.0 / d).sum(axis=2))
            z[live, :K] = zo - corr
            done = _top_converged(np.abs(zo), corr, w, top_k, z[live, :K])
            conv[live[done]] = True
            live = live[~done]
            if not live.size:
                break
        # the fixed roots: one Newton step; none may reach the outer ones
        rows = np.flatnonzero(conv)
        if rows.size:
            zf = z[rows, K:]
            p, dp = _p_and_dp(zf, cvals[rows], exps)
            w = p / dp
            thr = np.sort(np.abs(z[rows, :K]), axis=1)[:, -top_k]
            held = (np.all(np.abs(zf) + np.abs(w) < thr[:, None] * (1.0 - 1e-9), axis=1)
                    & np.all(np.isfinite(w), axis=1))
            z[rows, K:] = zf - w
            conv[rows[~held]] = False
    return z, conv
