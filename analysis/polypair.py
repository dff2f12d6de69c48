r"""The pair intervals of the one-parameter table route (:mod:`analysis.polytable`).

Above core degree ``_DOM_MAX_DEGREE`` a base interval of the table where the
dominant pair turns from real to complex fails the interval certificate of
the dominant root.  It first takes the pair certificate (:func:`_pair_table`:
exactly two roots outside a circle below the top two, by the argument
principle over the interval's box) and is then not refined.  Its cells take
Newton from both of the pair's warm starts ``c +- sqrt(c^2 - P)``
(:func:`_pair_start`: cubic Hermite in ``u`` of the pair's centre ``c`` and
product ``P``, :func:`_pair_of_roots`), accepted by :func:`_pair_accept`
(the theorem in :func:`_pair_cells`).

References: P. Henrici, Applied and Computational Complex Analysis I, 1974
(argument principle, inclusion discs).
"""

from __future__ import annotations

import numpy as np

from .polystab import _NEWTON_MAX_ITER, _RHO_TOL, _U
from .polytable import _BOX_SLACK, _SEP_FRACTIONS, _box_count_ok, _dominant_slope, _hermite_terms

__all__ = []


def _pair_of_roots(fam, roots, u, b):
    """The top pair of each row of roots (nodes at ``u``, ``b``): ``(m2, m3,
    c, P, dc, dP)``, the second and third largest moduli (every root counted,
    a conjugate pair twice; 0 where there is none), the centre ``c = (r1 +
    r2) / 2`` and product ``P = r1 r2`` of the two roots of largest modulus
    and their slopes in ``u`` (from the roots' :func:`_dominant_slope`).
    ``c`` and ``P`` are smooth in the parameter where the pair turns from
    real to complex, unlike the roots: the warm start of
    :func:`_pair_cells`."""
    m, nd = roots.shape
    mod = np.abs(roots)
    order = np.argsort(-mod, axis=1)
    ms = np.concatenate([np.take_along_axis(mod, order, axis=1), np.zeros((m, 2))], axis=1)
    r1 = roots[np.arange(m), order[:, 0]]
    r2 = roots[np.arange(m), order[:, 1]]
    s1 = _dominant_slope(fam, r1, u, b)
    s2 = _dominant_slope(fam, r2, u, b)
    return (ms[:, 1], ms[:, 2], 0.5 * (r1 + r2), r1 * r2, 0.5 * (s1 + s2),
            s1 * r2 + s2 * r1)


def _pair_table(nb_arr, nd_arr, rows, fam):
    r"""Pair certificates of the base intervals ``rows`` (level 0 of
    :func:`_dominant_table`: ``nb_arr``, ``nd_arr`` their end nodes and node
    data, fields 5-8 of :func:`_pair_of_roots`).

    A separating radius ``R`` between ``m3`` (the larger third modulus of the
    ends) and ``m2`` (the smaller second one), ``R = m3 + f (m2 - m3)`` for
    ``f`` in ``_SEP_FRACTIONS``, is certified when every polynomial of the
    family on the interval (its box widened by ``_BOX_SLACK``, as
    :func:`_certify_intervals`) has exactly ``nd - 2`` zeros in ``|z| < R``
    and none on the circle (:func:`_box_count_ok` with ``k = 2``): then
    exactly two roots lie outside ``R`` for every ``b`` in the interval,
    whether they are a complex pair or two real roots.  The node data are
    warm starts only.  Returns a dict: ``rows``, ``good``, ``pR`` and the
    linear warm-start terms ``pc``, ``pdc``, ``pP``, ``pdP`` of the pair's
    centre and product (:func:`_pair_cells`)."""
    lo = [a[rows, 0] for a in nd_arr]
    hi = [a[rows, 1] for a in nd_arr]
    bl, bh = nb_arr[rows, 0], nb_arr[rows, 1]
    m2 = np.minimum(lo[5], hi[5])
    m3 = np.maximum(lo[6], hi[6])
    sep = (m2 > m3 * (1.0 + 1e-9)) & (m2 > 0)
    eta = _BOX_SLACK * np.maximum(np.abs(bl), np.abs(bh)) + 1e-300
    bm = 0.5 * (bl + bh)
    hw = (0.5 * (bh - bl) + eta) * (1.0 + 4.0 * _U) + _U * np.abs(bm)
    fr = np.asarray(_SEP_FRACTIONS)
    good = np.zeros(rows.size, dtype=bool)
    R = np.ones(rows.size)
    for f in fr:
        todo = np.flatnonzero(sep & ~good)
        if not todo.size:
            break
        Rc = m3[todo] + f * (m2[todo] - m3[todo])
        okc = _box_count_ok(bm[todo], hw[todo], Rc, np.full(todo.size, 2), fam)
        good[todo[okc]] = True
        R[todo[okc]] = Rc[okc]
    h = fam["_h"]
    ac, cc = _hermite_terms(good, lo[7], hi[7], lo[9], hi[9], h)
    aP, cP = _hermite_terms(good, lo[8], hi[8], lo[10], hi[10], h)
    return dict(rows=rows, good=good, pR=R, pc=lo[7], pdc=hi[7] - lo[7], pac=ac, pcc=cc,
                pP=lo[8], pdP=hi[8] - lo[8], paP=aP, pcP=cP)


def _pair_cells(cs, b, j, cen, one, two, fam, tab, tol=_RHO_TOL):
    r"""Certified spectral radius of cells in a pair-certified interval
    (:func:`_pair_table`: exactly two roots outside ``|z| = R`` for every
    ``b`` of the interval), from the Newton iterates ``one``, ``two`` (each
    ``(z, |z|, e)``, ``e`` the radius of an inclusion disc about ``z``) of the
    pair's two warm starts ``c +- sqrt(c^2 - P)`` (:func:`_pair_start`, ``cen``
    the centres ``c``).  Accepted (:func:`_pair_accept`), with ``2 e <= tol
    max(1, rho)``, the cell's ``b`` in the interval and the family's fit
    checked:

    * a disc with ``|Im z_i| > e_i`` outside the circle (``|z_i| - e_i >
      R``): it and its mirror image are disjoint and hold two roots outside
      ``R``, so exactly the two, of modulus ``|z_i| +- e_i``: ``rho = |z_i|``,
      ``e = e_i``;
    * else both discs meet the real axis (``|Im z_i| <= e_i``), are disjoint
      (``|z1 - z2| > e1 + e2``) and lie outside the circle: each holds a
      root, so they hold exactly the two outside ``R``, and ``rho = max_i
      |r_i|`` lies within ``e = max(e1, e2)`` of ``max(|z1|, |z2|)``.

    Where that fails, the discs about the same iterates from ``p`` evaluated
    there, the smaller of the Newton and the Rouche disc (the latter holds
    exactly one root: :func:`analysis.polycluster._direct_discs`; a
    converged iterate's Newton disc is ``nd / 2`` times wider, too wide
    beside the other root of a near-double pair); and where both iterates
    found one root of a real pair, the other is sought from the reflection
    ``2 c - z`` of the converged one about the pair's centre
    (:func:`_newton_pair`).  Returns ``(rho, ok, z, e)``."""
    with np.errstate(all="ignore"):
        R = tab["pR"].take(j)
        (za, ra, ea), (zb, rb, eb) = one, two
        rho, ok, z, e = _pair_accept(za, ra, ea, zb, rb, eb, R, tol)
        bad = np.flatnonzero(~ok)
        if bad.size:  # the discs from an evaluation at the iterates
            csb = [v if isinstance(v, float) else v[bad] for v in cs]
            ee = _tight_discs(np.stack([za[bad], zb[bad]], axis=1), csb, fam)
            ea, eb = ea.copy(), eb.copy()
            ea[bad], eb[bad] = np.fmin(ea[bad], ee[:, 0]), np.fmin(eb[bad], ee[:, 1])
            r2, ok2, z2, e2 = _pair_accept(za[bad], ra[bad], ea[bad], zb[bad], rb[bad],
                                           eb[bad], R[bad], tol)
            rho[bad], z[bad], e[bad], ok[bad] = r2, z2, e2, ok2
        conv_a = 2.0 * ea <= tol * np.maximum(1.0, ra)
        conv_b = 2.0 * eb <= tol * np.maximum(1.0, rb)
        again = np.flatnonzero(~ok & (conv_a | conv_b))
        if again.size:
            zc = np.where(conv_a, za, zb)[again]
            rc = np.where(conv_a, ra, rb)[again]
            ec = np.where(conv_a, ea, eb)[again]
            csa = [v if isinstance(v, float) else v[again] for v in cs]
            zd, rd, ed = _newton_pair(2.0 * cen[again] - zc, csa, fam, tol)
            ed = np.fmin(ed, _tight_discs(zd[:, None], csa, fam)[:, 0])
            r2, ok2, z2, e2 = _pair_accept(zc, rc, ec, zd, rd, ed, R[again], tol)
            rho[again], z[again], e[again], ok[again] = r2, z2, e2, ok2
        ok &= (b >= tab["lo"].take(j)) & (b <= tab["hi"].take(j))
        for col in fam["check"]:  # affine fit of the other varying columns
            ok &= (np.abs(cs[col] - (fam["c0"][col] + b * fam["r"][col]))
                   <= fam["allow"][col])
    return rho, ok, z, e


def _tight_discs(z, cs, fam):
    """Inclusion radii about ``z`` (m, k) of the cells' polynomials (columns
    ``cs``): the smaller of the Newton disc and the Rouche disc, from ``p``
    evaluated at ``z`` (:func:`analysis.polycluster._direct_discs`, every
    row tried)."""
    from .polycluster import _direct_discs

    m = z.shape[0]
    cv = np.empty((m, len(cs)))
    for col, c in enumerate(cs):
        cv[:, col] = c
    return _direct_discs(z, cv, fam["exps"], fam["nd"], fam.get("crel", 0.0),
                         rouche=np.ones(m, dtype=bool))


def _pair_accept(za, ra, ea, zb, rb, eb, R, tol):
    """The acceptance of :func:`_pair_cells` from two iterates and their
    discs: ``(rho, ok, z, e)`` (``ok`` without the interval's range and
    fit checks)."""
    conv_a = 2.0 * ea <= tol * np.maximum(1.0, ra)
    conv_b = 2.0 * eb <= tol * np.maximum(1.0, rb)
    out_a = conv_a & (ra - ea > R)
    out_b = conv_b & (rb - eb > R)
    cx_a = out_a & (np.abs(za.imag) > ea)
    cx_b = out_b & (np.abs(zb.imag) > eb) & ~cx_a
    two = (out_a & out_b & ~cx_a & ~cx_b & (np.abs(za.imag) <= ea)
           & (np.abs(zb.imag) <= eb) & (np.abs(za - zb) > ea + eb))
    rho = np.where(cx_a, ra, np.where(cx_b, rb, np.maximum(ra, rb)))
    e = np.where(cx_a, ea, np.where(cx_b, eb, np.maximum(ea, eb)))
    z = np.where(cx_a | (two & (ra >= rb)) | (~cx_b & ~two & conv_a), za, zb)
    ok = (cx_a | cx_b | two) & (2.0 * e <= tol * np.maximum(1.0, rho))
    return rho, ok, z, e


#: Newton steps of :func:`_pair_cells` before the first check, then up to
#: ``_NEWTON_MAX_ITER`` in all where not converged (README path/human, the
#: 517 cells of its pair interval: both iterates converged on 304 of 394
#: after 4 steps, 383 after 6, 386 after 10).
_PAIR_STEPS = 4


def _newton_pair(z, cs, fam, tol):
    """:func:`_newton_dominant` with ``_PAIR_STEPS`` steps, then the rest of
    ``_NEWTON_MAX_ITER`` on the cells whose disc is not yet within ``tol``."""
    from .polychunk import _newton_dominant  # (it imports this module)

    z, rho, e = _newton_dominant(z, cs, fam, _PAIR_STEPS)
    slow = np.flatnonzero(~(2.0 * e <= tol * np.maximum(1.0, rho)))
    if slow.size:
        csl = [c if isinstance(c, float) else c[slow] for c in cs]
        z[slow], rho[slow], e[slow] = _newton_dominant(z[slow], csl, fam,
                                                       _NEWTON_MAX_ITER - _PAIR_STEPS)
    return z, rho, e


def _pair_start(tab, j, w):
    """The pair's centre ``c`` and ``sqrt(c^2 - P)`` at the cells (interval
    ``j``, coordinate ``w``): cubic Hermite in ``u`` of the ends' centres and
    products and their slopes (:func:`_pair_of_roots`, :func:`_hermite_terms`)."""
    v = 1.0 - w
    c = tab["pc"].take(j) + w * (tab["pdc"].take(j) + v * (
        tab["pac"].take(j) * v - tab["pcc"].take(j) * w))
    P = tab["pP"].take(j) + w * (tab["pdP"].take(j) + v * (
        tab["paP"].take(j) * v - tab["pcP"].take(j) * w))
    with np.errstate(all="ignore"):
        return c, np.sqrt(c * c - P)
