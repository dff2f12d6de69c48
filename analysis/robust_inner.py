r"""Zero exclusion on one operator cell: the inner frequency x gain test.

On an operator cell the polynomial at one gain lies in a zonotope plus a
disc (section "Zero exclusion" of :mod:`analysis.robust_bnb`); a row
``Omega x [g_a, g_b]`` passes when one direction separates zero from the
sets at both gains (:func:`_inner`).  :func:`_cell_parts` stacks a batch of
cells' Chebyshev terms; :func:`_refine` bisects an operator cell or sets it
aside (shared by the branch and bounds of :mod:`analysis.robust_bnb`,
:mod:`analysis.coupled_bnb` and :mod:`analysis.robust_rotation`).
"""

from __future__ import annotations

import math

import numpy as np

from .robust_family import _EPS, NoFamily, _simplex_of

__all__ = []


#: Initial frequency cells on [0, pi].
_W0 = 128


#: Most inner (frequency x gain) refinement levels per operator cell.
_INNER_LEVELS = 24


#: Most inner cells per operator cell before the operator cell is split.
_INNER_MAX = 4096


#: Smallest operator cell (relative to the box) before it is undecided.
_MIN_CELL = 1e-7


#: Nonlinear Chebyshev terms per operator cell kept frequency-coherent (the
#: rest enter the remainder by their absolute sums).
_COHERENT = 16


def _rounding_terms(K, d, n_alpha):
    """The derivation's two sums in units of ``u S`` (:func:`_cell_parts`'
    docstring; ``m = K - 1``): items 1-6, ``117 + 3d + (90 + 0.03 d) m +
    (0.11 + 0.0004 d) m^2``, and the sums over the ``n_alpha`` Chebyshev
    terms, ``n_c (1 + 0.0123 m)`` with ``n_c = (n_alpha + 1) K + 2``; the one
    place they are written (:func:`_allowance_derived` and
    :func:`analysis.robust_rotation._route_derived` add their own items)."""
    m = K - 1
    items = 117 + 3 * d + (90 + 0.03 * d) * m + (0.11 + 0.0004 * d) * m * m
    return items, ((n_alpha + 1) * K + 2) * (1 + 0.0123 * m)


def _allowance_derived(K, d, n_alpha=None):
    """True where :func:`_cell_parts`' rounding allowance is derived (its
    docstring, items 1-6: ``K >= 2`` terms, ``d <= 8`` axes at ``K = 2``,
    ``d <= 90`` above; with ``n_alpha``, the number of Chebyshev terms, also
    the sums over them: items 1-6 ``+ ((n_alpha + 1) K + 2)(1 + 0.0123 m) +
    1 <= 64 K^2``, audit16)."""
    if not (K >= 2 and d <= (8 if K == 2 else 90)):
        return False
    if n_alpha is None:
        return True
    items, sums = _rounding_terms(K, d, n_alpha)
    return items + sums + 1 <= 64 * K * K


def _cell_parts(Ta, Tb, ea, eb, d, k):
    """The Chebyshev terms of a batch of operator cells, stacked.

    Returns a dict of arrays over the cells (first axis): ``a0, b0`` (C, K)
    the constant terms, ``al, bl`` (C, d, K) the linear ones, ``an, bn``
    (C, S, K) the largest nonlinear ones (kept coherent in frequency), the
    absolute sums of the rest ``ra, rb`` (plus the rounding bounds), ``ka,
    kb`` = ``sum_{alpha != 0} sum_k k |c|`` (the frequency Lipschitz sums),
    ``k2a, k2b`` = ``sum_k k^2 |c_0|``, ``k1b0`` = ``sum_k k |b_0|``,
    ``babs`` a bound of ``|b(e^{jw}; u)|`` over the cell and every ``w``,
    ``rnd`` a rounding allowance of the evaluation and ``mass`` (C, d) the
    nonlinear mass per axis (the split rule).

    The allowance ``rnd = 32 K eps sum|c| (1 + k_max)`` (``eps = 2^-52``,
    ``sum|c|`` over every term of both polynomials, ``k = 0 .. k_max``,
    ``K = k_max + 1 >= 2``) enters :func:`_inner`'s disc as ``rnd (1 +
    |g|)``.

    **Assumption** (the one fact outside IEEE double arithmetic, rounding to
    nearest): the grid values ``E_k = np.exp(1j * y)`` at the arguments
    ``y = fl(k w)`` the code forms (:func:`_grid_mid`, and the refined rows'
    ``np.exp(1j * np.outer(w, k))`` in :func:`_inner`; ``1j * y`` is exactly
    ``0 + j y``) have real and imaginary parts within ``L = 8`` ulp of ``cos
    y`` and ``sin y`` (the ulp of the correctly rounded value, glibc's
    measure).  numpy's complex ``exp`` is ``npy_cexp``: the C library's
    ``cexp`` where the build found it, else numpy's own (FreeBSD msun) from
    ``cos`` and ``sin``; glibc's manual ("Known Maximum Errors in Math
    Functions") lists for x86_64 at most 2 ulp (real part) and 1 ulp
    (imaginary part) for ``cexp`` and 1 ulp for ``sin`` and ``cos``.  On
    this machine (glibc 2.36, numpy 2.4, no AVX-512) the values equal
    ``math.cos``/``math.sin`` bit for bit (the 128 x 601 level-0 grid) and
    lie within 0.51 ulp of the exact values (measured on the grids and
    ``k`` ranges the code uses).  tests/test_rounding_assumptions.py
    measures the same calls against mpmath at 50 digits and fails on a
    platform whose ``exp`` exceeds ``L``, rather than letting it certify.

    **Derivation** (``u = 2^-53``, ``m = k_max >= 1``, ``S = sum |a| + |g|
    sum |b|`` over every term at a gain ``g``, so ``rnd (1 + |g|) >= 64 K (1
    + m) u S = 64 (1 + m)^2 u S``).  The proof in :func:`_inner` needs the
    disc to hold, besides the family's own bounds, the following, each in
    units of ``u S``:

    1. the grid values: ``|E_k - e^{jkw}| <= (sqrt(2) L + 4k) u`` (the
       assumption, and ``|fl(kw) - kw| <= u k w < 4 k u`` for ``w < 3.2``):
       ``sqrt(2) L + 4m``;
    2. the complex inner products over ``k`` (einsum, any order, with or
       without FMA: real and imaginary parts are real inner products of
       length ``2K``, within ``gamma_{2K}`` of the sums of magnitudes,
       Higham eq. 3.5, ``|E_k| <= 1 + sqrt(2) L u``): ``2.9 K``;
    3. ``F = FA + g FB`` (one product and one sum a part): 3;
    4. the frequency generator ``r_w (dA + g dB)`` (items 1-3 with ``k |c|``
       for ``|c|``, times ``r_w <= pi / 256``) and its product:
       ``0.013 m (sqrt(2) L + 7m + 6)``;
    5. the sums that form the radius ``R`` (at most 16 + 7 terms) and the
       support gaps (``d + 1`` generators, ``d`` the cell's axes): within
       ``gamma_{32 + d}`` of their magnitudes, ``2 S (1 + r_w m + (r_w
       m)^2)``, plus ``gamma_{32 + d}`` of the family's bounds, the
       allowance itself and ``sag`` in ``R`` (counted as at most ``S``; this
       holds wherever the disc is proved: the three are terms of ``R``, and a
       positive support gap needs ``R < Re(v* C) <= |C| <= S (1 +
       gamma_{2K}) (1 + sqrt(2) L u)``, ``C`` the set's centre, ``2K`` grid
       values times terms of ``S``; where they exceed it, the disc test
       itself fails, so the premise needs no check of its own):
       ``(64 + 2d) (1 + 0.013 m + 0.0002 m^2) + 32 + d``;
    6. the rows' frequency coverage: the rows are floats ``w +- r_w``
       (initial ``(2i+1) r_w0``, ``r_w0 = fl(pi)/256`` exact; each split
       rounds ``w +- r_w/2`` once, by at most ``u (pi + pi/256) < 3.2 u``,
       at most 24 levels), so every ``w`` in ``[0, pi]`` lies within ``25
       * 3.2 u + (pi - fl(pi)) < 82 u`` of a row, where the polynomial
       differs by at most that times ``sum k |c| <= m S``: ``82 m``.

    With ``L = 8`` the sum is below ``117 + 3d + (90 + 0.03 d) m + (0.11 +
    0.0004 d) m^2`` against ``64 (1 + m)^2``: covered for ``m = 1`` with
    ``d <= 8`` axes (by 1.12x at ``d = 8``) and for ``m >= 2`` with ``d <=
    90`` (2.5x at ``m = 3``, ``d = 4``; 7.4x at ``m = 10``; 32x at ``m =
    47``); ``L`` may be 35 ulp at ``m = 1``, ``d = 4`` (more for larger
    ``m``).  The test checks items 1 and 6 against mpmath and exact
    rationals, and the allowance against this
    sum for ``K = 2 .. 601`` (``MAX_LOOP_ORDER`` 600).  Outside what is
    derived (``K < 2``; ``d > 8`` at ``m = 1``; ``d > 90``) it raises
    :class:`~analysis.robust_family.NoFamily` (:func:`_allowance_derived`):
    the callers then fall back to a method that certifies nothing.

    Items 7-10, the gain paths of :mod:`analysis.robust_rotation` (their
    ``sag``, end gains, ``clip`` and midpoints), are derived in that module's
    docstring (audit16), with one more item both routes share: the sums
    formed here over all ``n_alpha`` terms (``ra, rb, ka, kb, k2a, k2b,
    babs``, ``tot_abs``), each of at most ``n_c = (n_alpha + 1) K + 2``
    terms, cost ``n_c (1 + 0.0123 m) + 1`` more (item 5's premise makes the
    relative parts ``<= n_c u R <= n_c u S``; ``ka``, ``kb`` are differences,
    whose constant term's part is the ``0.0123 m``; the gain routes' ``b_row``
    adds ``d + 22``).  :func:`_allowance_derived` with ``n_alpha`` checks it
    and this function refuses (NoFamily) where it fails: at ``m = 1, d = 8``
    the slack (~25 ``u S``) admits ``n_alpha = 9`` (degree 1) only;
    :func:`analysis.robust_bnb.family` checks the same before any cell.  The
    package's families are inside (smallest margin 1.45x: the
    lifted path with four axes, ``K = 34``, ``n_alpha = 1001``, whose sum is
    ``~51 000 u S`` against ``73 984``; a fifth axis at the same ``K``,
    ``n_alpha = 3003``, would be refused).
    :func:`analysis.robust_rotation._route_derived` checks the whole sum on
    the gain routes.  Item 5's premise uses ``|v| <= 1 + 2u`` for the
    computed unit directions ``D / |D|`` and the terms of ``R`` being
    non-negative (the gain paths' ``sag`` is formed with ``|g|``)."""
    C, K = Ta.shape[0], Ta.shape[-1]
    if not _allowance_derived(K, d, Ta.shape[1]):
        raise NoFamily(f"the evaluation's rounding allowance is derived for K >= 2 terms "
                       f"and d <= 8 axes at K = 2, d <= 90 above, and the sums over the "
                       f"terms for n_alpha with items 1-6 + ((n_alpha + 1) K + 2)(1 + 0.0123 m)"
                       f" + 1 <= 64 K^2 (K={K}, d={d}, n_alpha={Ta.shape[1]})")
    deg = _simplex_of(Ta.shape[1], d)["deg"]               # (nalpha, d)
    tot = deg.sum(axis=1)
    i0 = int(np.nonzero(tot == 0)[0][0])
    il = [int(np.nonzero((tot == 1) & (deg[:, i] == 1))[0][0]) for i in range(d)]
    inl = np.nonzero(tot >= 2)[0]
    A = Ta.reshape(C, -1, K)
    B = Tb.reshape(C, -1, K)
    An, Bn = A[:, inl], B[:, inl]
    absA, absB = np.abs(An).sum(2), np.abs(Bn).sum(2)      # (C, nnl)
    m = absA + absB
    S = min(_COHERENT, inl.size)
    order = np.argsort(-m, axis=1)
    keep, rest = order[:, :S], order[:, S:]
    r = np.arange(C)[:, None]
    ra = np.take_along_axis(absA, rest, 1).sum(1) + ea.sum(1)
    rb = np.take_along_axis(absB, rest, 1).sum(1) + eb.sum(1)
    aA, aB = np.abs(A), np.abs(B)
    tot_abs = aA.sum((1, 2)) + aB.sum((1, 2))
    mass = np.stack([(m * (deg[inl, i] >= 1)).sum(1) for i in range(d)], axis=1)
    return dict(
        a0=A[:, i0], b0=B[:, i0], al=A[:, il], bl=B[:, il],
        an=An[r, keep], bn=Bn[r, keep], ra=ra, rb=rb,
        ka=(aA * k).sum((1, 2)) - (aA[:, i0] * k).sum(1),
        kb=(aB * k).sum((1, 2)) - (aB[:, i0] * k).sum(1),
        k2a=(aA[:, i0] * k * k).sum(1), k2b=(aB[:, i0] * k * k).sum(1),
        k1b0=(aB[:, i0] * k).sum(1), babs=aB.sum((1, 2)) + eb.sum(1),
        rnd=32 * K * _EPS * tot_abs * (1.0 + k.max()), mass=mass)


def _directions(C, gens):
    """Trial unit directions (R, J) for a zonotope ``C + sum [-1, 1] gens``:
    ``C``, the normals of the generators, the nearest-vertex iterates."""
    dirs = [C]
    for j in range(gens.shape[1]):
        dirs += [1j * gens[:, j], -1j * gens[:, j]]
    v = C
    for _ in range(3):
        s = np.sign(np.real(np.conj(v)[:, None] * gens))
        v = C - (s * gens).sum(axis=1)
        dirs.append(v)
    return dirs


def _support_gap(D, C, gens, R):
    """``Re(v* C) - sum_j |Re(v* gens_j)| - R`` for directions ``D`` (R, J)."""
    lin, harm = _support_parts(D, C, gens)
    return lin - harm.sum(axis=2) - R[:, None]


def _support_parts(D, C, gens):
    """The terms of :func:`_support_gap`: ``Re(v* C)`` (R, J) and
    ``|Re(v* gens_j)|`` (R, J, G), each element one product of its operands
    (so the terms of any subset of the generators are these elements)."""
    return (np.real(np.conj(D) * C[:, None]),
            np.abs(np.real(np.conj(D)[:, :, None] * gens[:, None, :])))


def _grid_mid(W, K):
    """``e^{jkw}`` at the centres of W equal cells of [0, pi], cached."""
    key = ("mid", W, K)
    if key not in _GRIDS:
        w = (np.arange(W) + 0.5) * math.pi / W
        _GRIDS[key] = np.exp(1j * np.outer(w, np.arange(K)))
    return _GRIDS[key]


def _refine(lo, hi, score, full, undecided, new_lo, new_hi, *, min_cell=_MIN_CELL,
            aspect=None):
    """Bisect an open cell ``[lo, hi]`` (unit coordinates, 1-D arrays) across
    its highest-``score`` axis, appending the halves to ``new_lo``/``new_hi``;
    or set it aside in ``undecided`` when no side is wider than ``min_cell``
    or the work bound is reached (``full``).  With ``aspect``, an axis
    narrower than ``1/aspect`` of the widest is not cut (the widest is)."""
    width = hi - lo
    if np.max(width) <= min_cell or full:
        undecided.append((lo.copy(), hi.copy()))
        return
    ax = int(np.argmax(score))
    if aspect is not None and width[ax] < width.max() / aspect:
        ax = int(np.argmax(width))
    mid = 0.5 * (lo[ax] + hi[ax])
    l1, h1, l2, h2 = lo.copy(), hi.copy(), lo.copy(), hi.copy()
    h1[ax] = l2[ax] = mid
    new_lo += [l1, l2]
    new_hi += [h1, h2]


def _inner(cp, g_lo, g_hi, k, gain=None):
    r"""Zero exclusion on ``[0, pi] x [g_lo, g_hi]`` for a batch of operator cells.

    Rows are frequency x gain cells ``(w_c +- r_w) x [g_1, g_2]`` of one
    operator cell.  For a fixed gain ``g`` the polynomial is
    ``sum_alpha T_alpha(u) c_alpha(w)`` with ``c_alpha(w) = sum_k (a_{alpha,k}
    + g b_{alpha,k}) e^{jkw}``, so on the row it lies in the zonotope ``c_0 +
    r_w c_0' s + sum_i c_{e_i} u_i`` (``s, u_i`` in [-1, 1]) plus a disc of
    radius

    .. math::

        R = \sum_{|\alpha| \ge 2} |c_\alpha(w_c)|
          + r_w \sum_{\alpha \ne 0} \sum_k k |a + g b|
          + \tfrac{r_w^2}{2} \sum_k k^2 |a_0 + g b_0|
          + \text{rest} + \text{rounding}

    (``|T_alpha| <= 1``, ``|e^{jx} - 1 - jx| <= x^2/2``; the largest
    nonlinear terms at the row's ``w_c``, the others by absolute sums).
    Being affine in ``g``, the polynomial on the row lies in the convex hull
    of the sets at ``g_1`` and ``g_2``: one direction ``v`` with
    ``Re(v* x) > 0`` on both excludes zero from the whole row.  Rows that
    do not pass are split in frequency (a set at one gain fails but perfect
    frequency resolution would close its deficit), in gain (each set passes
    alone), or their operator cell is given up for splitting.  Returns
    ``(ok, score)`` per cell: the proof, and the split score per axis.

    ``gain`` (optional) replaces the real gain interval by a path of complex
    gains (:mod:`analysis.robust_rotation`): ``gain.init(w, rw)`` the
    parameter interval of each initial row, ``gain.ends(t1, t2, w, rw)`` the
    complex gains at its ends and the largest distance ``sag`` of the path
    from their chord (added as ``sag`` times a bound of ``|b|`` on the row
    to both sets), and
    ``gain.clip(w, rw, t1, t2)`` the rows' intervals after a frequency split
    and which rows remain needed, ``gain.w_first(w, rw, t1, t2)`` the rows
    whose arc ends where ``w`` sets it (never given up: a split moves that
    end) and those to split in frequency first."""
    C, d = cp["al"].shape[0], cp["al"].shape[1]
    W = _W0
    rw0 = 0.5 * math.pi / W
    wg = (np.arange(W) + 0.5) * 2 * rw0
    cell = np.repeat(np.arange(C), W)
    w = np.tile(wg, C)
    rw = np.full(cell.size, rw0)
    if gain is None:
        g1 = np.full(cell.size, float(g_lo))
        g2 = np.full(cell.size, float(g_hi))
    else:
        g1, g2 = gain.init(w, rw)
    Ad = np.concatenate([cp["a0"][:, None], cp["al"], cp["an"]], axis=1)   # (C, s, K)
    Bd = np.concatenate([cp["b0"][:, None], cp["bl"], cp["bn"]], axis=1)
    jk = 1j * k
    ja0, jb0 = jk * cp["a0"], jk * cp["b0"]
    ok = np.ones(C, dtype=bool)
    score = np.zeros((C, d))
    count = np.zeros(C, dtype=np.int64)
    for level in range(_INNER_LEVELS + 1):
        if cell.size == 0:
            break
        np.add.at(count, cell, 1)
        if level == 0:
            E0 = _grid_mid(W, k.size)
            FA = np.einsum("wk,csk->cws", E0, Ad).reshape(C * W, -1)
            FB = np.einsum("wk,csk->cws", E0, Bd).reshape(C * W, -1)
            dA = np.einsum("wk,ck->cw", E0, ja0).reshape(-1)
            dB = np.einsum("wk,ck->cw", E0, jb0).reshape(-1)
        else:
            E0 = np.exp(1j * np.outer(w, k))                        # (R, K)
            FA = np.einsum("rk,rsk->rs", E0, Ad[cell])
            FB = np.einsum("rk,rsk->rs", E0, Bd[cell])
            dA = np.einsum("rk,rk->r", E0, ja0[cell])
            dB = np.einsum("rk,rk->r", E0, jb0[cell])
        sets = []
        if gain is None:
            ends, sag = (g1, g2), 0.0
        else:
            *ends, sag = gain.ends(g1, g2, w, rw)   # 2 gains (an arc) or 3 (a sector)
            # |b(e^{jw}; u)| on the row: its terms at w_c, the rest, and the
            # frequency Lipschitz sums
            b_row = (np.abs(FB).sum(axis=1) + cp["rb"][cell]
                     + rw * (cp["kb"][cell] + cp["k1b0"][cell]) + cp["rnd"][cell])
            sag = sag * np.minimum(b_row, cp["babs"][cell])
        for g in ends:
            F = FA + g[:, None] * FB
            ag = np.abs(g)
            gens = np.concatenate([(rw * (dA + g * dB))[:, None], F[:, 1:1 + d]], axis=1)
            R_w = (rw * (cp["ka"][cell] + ag * cp["kb"][cell])
                   + 0.5 * rw * rw * (cp["k2a"][cell] + ag * cp["k2b"][cell]))
            R = (np.abs(F[:, 1 + d:]).sum(axis=1) + cp["ra"][cell] + ag * cp["rb"][cell]
                 + R_w + cp["rnd"][cell] * (1.0 + ag) + sag)
            sets.append((F[:, 0], gens, R, R_w, sag))
        D = np.stack(sum((_directions(x[0], x[1]) for x in sets), [])
                     + [sum(x[0] for x in sets)], axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            D = D / np.abs(D)
        D = np.where(np.isfinite(D), D, 0.0)
        # the support terms once per set: the gaps below without the frequency
        # generator, R_w or the sag take the same elements (one product each)
        parts = [_support_parts(D, Cv, gens) for Cv, gens, _, _, _ in sets]
        sums = [harm.sum(axis=2) for _, harm in parts]
        gaps = [lin - sh - x[2][:, None] for (lin, _), sh, x in zip(parts, sums, sets)]
        both = np.min(gaps, axis=0).max(axis=1)
        fail = ~(both > 0)
        if not np.any(fail):
            break
        split_w = np.zeros(cell.size, dtype=bool)
        qrow = np.zeros(cell.size, dtype=bool)
        hq = np.zeros((cell.size, d))
        r = np.arange(cell.size)
        for (Cv, gens, R, R_w, S), gp, (lin, hs), sh in zip(sets, gaps, parts, sums):
            jb = np.argmax(gp, axis=1)
            best = gp[r, jb]
            harm = hs[r, jb]   # |Re(v* gens_j)| at the best direction v = D[r, jb]
            bad = fail & ~(best > 0)
            # the same set without the frequency generator and R_w: what
            # perfect frequency resolution at w_c would leave
            sh1 = np.ascontiguousarray(hs[:, :, 1:]).sum(axis=2)
            no_w = (lin - sh1 - (R - R_w)[:, None]).max(axis=1)
            if gain is None:
                split_w |= bad & (no_w > 0)
                qrow |= bad & ~(no_w > 0)
            else:  # a gain path: its arc's sag (gone by splitting the arc) first
                no_s = (lin - sh - (R - S)[:, None]).max(axis=1)
                no_ws = (lin - sh1 - (R - R_w - S)[:, None]).max(axis=1)
                split_w |= bad & (no_w > 0) & ~(no_s > 0)
                qrow |= bad & ~(no_w > 0) & ~(no_s > 0) & ~(no_ws > 0)
            hq = np.maximum(hq, np.where(bad[:, None], harm[:, 1:], 0.0))
        if gain is not None:  # an arc that ends where the frequency sets it
            active, first = gain.w_first(w, rw, g1, g2)
            qrow &= ~active
            split_w = (split_w & ~active) | first
        give_up = qrow | (fail & (count[cell] > _INNER_MAX)) | \
            (fail & (level == _INNER_LEVELS))
        if np.any(give_up):
            cg = cell[give_up]
            ok[cg] = False
            np.maximum.at(score, cg, hq[give_up] + cp["mass"][cg])
        live = fail & ok[cell]
        split_w &= live
        split_g = live & ~split_w
        h = 0.5 * rw[split_w]
        gm = 0.5 * (g1[split_g] + g2[split_g])
        cell = np.concatenate([cell[split_w], cell[split_w], cell[split_g], cell[split_g]])
        w = np.concatenate([w[split_w] - h, w[split_w] + h, w[split_g], w[split_g]])
        rw = np.concatenate([h, h, rw[split_g], rw[split_g]])
        g1, g2 = (np.concatenate([g1[split_w], g1[split_w], g1[split_g], gm]),
                  np.concatenate([g2[split_w], g2[split_w], gm, g2[split_g]]))
        if gain is not None:
            g1, g2, need = gain.clip(w, rw, g1, g2)
            cell, w, rw, g1, g2 = cell[need], w[need], rw[need], g1[need], g2[need]
    score[~ok & (score.sum(axis=1) == 0)] = 1.0
    return ok, score


_GRIDS = {}
