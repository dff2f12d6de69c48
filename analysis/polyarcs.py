r"""The delay ring's crossings count in closed form, for ``z^e T(z) + b``, ``deg T <= 2``.

The first try of :func:`analysis.polyring._ring_count` (the rows it does
not decide go on to its sampled arcs).  On the circle ``z = R e^{i
theta}`` let ``c = z^e T(z) / b``; the zeros of ``p = b (1 + c)`` inside
the circle are the ``e + n_T(R)`` signed crossings of the negative real
axis by ``c`` less those on the *bad set* ``B = {|c| < 1}`` (crossings of
``(-1, 0)``, which do not wind ``1 + c`` about 0).  For a real monic ``T``
of degree 2, ``|T(R e^{i theta})|^2`` is a quadratic in ``cos theta``:

.. math:: Q(\cos\theta) = 4 t_2 R^2 \cos^2\theta + 2 t_1 R (R^2 + t_2) \cos\theta
          + (R^2 - t_2)^2 + t_1^2 R^2

(degree 1: ``R^2 + t_1^2 + 2 t_1 R cos theta``), so ``B`` is cut out of
``theta in [0, pi]`` by at most two boundary angles ``phi_k`` where ``Q =
|b|^2 / R^{2e}`` (and mirrored to ``[-pi, 0]``).  The count needs no
sample of the circle:

* **the set**: the sign of ``lambda = log |c|`` is certified at ``theta =
  0``, ``pi`` and at ``phi_k -+ delta`` for every polynomial of the
  coefficients' rounding box (the allowances of the sampled count:
  ``lambda``'s evaluation from ``T``'s root discs and ``eta_lambda``).  A
  member of the box is again a real monic ``T`` of degree <= 2 and a real
  ``b``, so its ``lambda`` has at most two sign changes on ``(0, pi)``: with
  the signs alternating across every bracket ``[phi_k - delta, phi_k +
  delta]`` and agreeing within every segment, each member's bad set has
  exactly one boundary in each bracket and none elsewhere.
* **the crossings**: the argument of ``c`` continuous along the upper half
  circle is

  .. math:: \chi(\theta) = \chi_0 + (e + n_T) \theta + \sum_{|r_i| < R}
            \mathrm{Arg}(1 - r_i e^{-i\theta} / R) + \sum_{|r_i| > R}
            \mathrm{Arg}(1 - R e^{i\theta} / r_i)

  (each principal value continuous: its argument has a positive real
  part), ``chi_0 = arg c(R)`` in ``{0, pi}``; ``chi(-theta) = 2 chi_0 -
  chi(theta)``, and ``chi(pi) = chi_0 + (e + n_T) pi``.  A bad arc
  ``[theta_a, theta_b]`` holds ``J(chi(theta_b)) - J(chi(theta_a))``
  signed crossings, ``J(x) = floor((x - pi) / (2 pi))``; a segment inside
  ``(0, pi)`` counts twice (its mirror), the segments at ``0`` and ``pi``
  once over the arc they form with their mirror.
* **the allowance**: every member's roots of ``T`` lie in the discs
  ``delta_i`` about the computed ``r_i`` (:func:`analysis.polyring._box_top_discs`),
  so its ``chi`` differs by at most ``sum_i delta_i / dist_i`` (``dist_i =
  ||r_i| - R| - delta_i``) plus ``eta_chi`` and the rounding; inside a
  bracket ``chi`` moves by at most ``(e + sum_i R / dist_i) delta``.  A
  row is decided when every ``chi(phi_k)`` is farther than that from an
  odd multiple of ``pi`` (no member has a crossing in a bracket, so each
  has the computed count).

Rows with no boundary in ``(0, pi)``, a boundary within ``delta`` of 0,
``pi`` or another, an uncertified sign or too small a margin are left
undecided (``ok`` False) for the sampled arcs.

References: P. Henrici, Applied and Computational Complex Analysis I
(1974), the argument principle.
"""

from __future__ import annotations

import numpy as np

from . import polyprofile as _prof
from .polystab import _U

__all__ = ["closed_arcs"]

#: Half-width (radians) of the brackets about the computed boundary angles.
_DELTA = 1e-8

#: Largest degree of ``T`` handled here (``|T|^2`` quadratic in ``cos theta``).
_MAX_DEG = 2


def _lam_at(P, cs, sn):
    """``lambda = log |c|`` at the points ``R (cs + i sn)`` (m, k) of the
    circle (real arithmetic: ``|z - r|^2 = R^2 + |r|^2 - 2 R (x cos + y
    sin)``), and its allowance per row (m, 1) plus ``1e-14 |lambda|``: the
    allowance of :func:`analysis.polyring._ring_level1` bounded over the
    circle by ``|z - r_i| >= dist_i + delta_i`` (the root discs' ``delta_i /
    (|z - r_i| - delta_i)`` and the distances' rounding ``8 u a2 / |z -
    r_i|^2``; a point off the circle by a few ``u`` is within the latter)."""
    R = P["R"][:, None]
    R2, R2x = R * R, 2.0 * R
    prod = None
    allow = P["eta_lam"].copy()
    for i in range(P["dT"]):
        ri = P["r"][:, i]
        x, y = ri.real[:, None], ri.imag[:, None]
        a2 = R2 + (x * x + y * y)
        q = np.multiply(x, cs)
        q += y * sn
        q *= R2x
        np.subtract(a2, q, out=q)
        np.maximum(q, 0.0, out=q)
        prod = q if prod is None else np.multiply(prod, q, out=prod)
        di, dd = P["dist"][:, i], P["d"][:, i]
        allow += dd / di + (8.0 * _U) * a2[:, 0] / ((di + dd) * (di + dd))
    lam = np.log(prod, out=prod)
    lam *= 0.5
    lam += (P["elr"] - P["lb"])[:, None]
    allow[~(np.isfinite(allow) & (allow >= 0))] = np.inf
    full = np.abs(lam)
    full *= 1e-14
    full += allow[:, None]
    if _prof._REC is not None:
        n, dT = lam.size, P["dT"]
        _prof.work("r", n * (7 * dT + 6), 7 * dT + 6)
        _prof.work("f", n, 1)
    return lam, full


def _boundaries(P):
    """``cos`` of the boundary angles: the roots ``c_hi >= c_lo`` in ``(-1,
    1)`` of ``Q(c) = |b|^2 / R^{2e}`` (nan where fewer: ``c_hi`` is the one
    root when there is one), the vertex ``c_v`` of ``Q`` clipped to ``[-1,
    1]`` (1 where ``a <= 0``) and ``Q``'s leading coefficient ``a``;
    approximations (certified by the caller)."""
    R, tc = P["R"], P["tc"]
    m = R.size
    R2 = R * R
    W = np.exp(2.0 * (P["lb"] - P["elr"]))
    if P["dT"] == 2:
        t1, t2 = tc[:, 1], tc[:, 2]
        a = 4.0 * t2 * R2
        bq = 2.0 * t1 * R * (R2 + t2)
        k = (R2 - t2) ** 2 + t1 * t1 * R2 - W
    else:
        t1 = tc[:, 1]
        a = np.zeros(m)
        bq = 2.0 * t1 * R
        k = R2 + t1 * t1 - W
    disc = bq * bq - 4.0 * a * k
    s = np.sqrt(np.where(disc >= 0, disc, np.nan))
    qq = -0.5 * (bq + np.where(bq >= 0, s, -s))
    lin = a == 0
    c1 = np.where(lin, -k / np.where(bq != 0, bq, np.nan), qq / np.where(lin, 1.0, a))
    c2 = np.where(lin, np.nan, k / np.where(qq != 0, qq, np.nan))
    c1[~(np.abs(c1) < 1.0)] = np.nan
    c2[~(np.abs(c2) < 1.0)] = np.nan
    c_hi = np.fmax(c1, c2)
    c_lo = np.where(np.isfinite(c1) & np.isfinite(c2), np.minimum(c1, c2), np.nan)
    c_v = np.clip(-bq / np.where(a > 0, 2.0 * a, np.nan), -1.0, 1.0)
    c_v[~np.isfinite(c_v)] = 1.0
    if _prof._REC is not None:
        _prof.work("r", 36 * m, 36)
        _prof.work("f", 2 * m, 2)
    return c_hi, c_lo, c_v, a


def _chi(P, c, s, phi, chi0):
    """``chi`` continuous from ``theta = 0`` at ``theta = phi`` (``cos``,
    ``sin`` given; module docstring), by real arithmetic: ``Arg(1 - r
    e^{-i theta} / R) = atan2(R (x s - y c), R^2 - R (x c + y s))`` for a
    root inside the circle, ``atan2(R (y c - x s), |r|^2 - R (x c + y s))``
    outside."""
    R = P["R"]
    chi = chi0 + (P["e"] + P["n_T"]) * phi
    for i in range(P["dT"]):
        ri = P["r"][:, i]
        x, y = ri.real, ri.imag
        inside = P["ar"][:, i] < R
        num = R * (x * s - y * c)
        den = np.where(inside, R * R, x * x + y * y) - R * (x * c + y * s)
        chi = chi + np.arctan2(np.where(inside, num, -num), den)
    return chi


def closed_arcs(P):
    """Crossings on the bad set per row (those that do not count) and ``ok``
    (module docstring), for the rows of :func:`analysis.polyring._ring_count`
    (its dict ``P``: ``tc``, ``r`` and ``ar = |r|``, ``d``, ``dist``, ``R``,
    ``elr``, ``lb``, ``argb``, ``n_T``, ``eta_lam``, ``eta_chi``, ``e``,
    ``dT``)."""
    R = P["R"]
    m = R.size
    lost = np.zeros(m, dtype=np.int64)
    ok = np.zeros(m, dtype=bool)
    dT, e = P["dT"], P["e"]
    if m == 0 or not 1 <= dT <= _MAX_DEG:
        return lost, ok
    r, d, nT, ar, dist = P["r"], P["d"], P["n_T"], P["ar"], P["dist"]
    dl = _DELTA
    cd, sd = np.cos(dl), np.sin(dl)
    with np.errstate(all="ignore"):
        c_hi, c_lo, c_v, a = _boundaries(P)
        one = np.isfinite(c_hi) & ~np.isfinite(c_lo)
        two = np.isfinite(c_lo)
        c1 = np.where(np.isfinite(c_hi), c_hi, 0.0)  # phi_1 (the smaller angle)
        c2 = np.where(two, c_lo, 0.0)
        s1, s2 = np.sqrt(1.0 - c1 * c1), np.sqrt(1.0 - c2 * c2)
        # the points: theta = 0, pi, phi_1 -+ delta, phi_2 -+ delta, the vertex
        cs = np.empty((m, 7))
        sn = np.empty((m, 7))
        cs[:, 0], sn[:, 0] = 1.0, 0.0
        cs[:, 1], sn[:, 1] = -1.0, 0.0
        for j, (c, s) in enumerate(((c1, s1), (c2, s2))):
            cs[:, 2 + j] = c * cd + s * sd      # phi - delta
            sn[:, 2 + j] = s * cd - c * sd
            cs[:, 4 + j] = c * cd - s * sd      # phi + delta
            sn[:, 4 + j] = s * cd + c * sd
        cs[:, 6], sn[:, 6] = c_v, np.sqrt(1.0 - c_v * c_v)
        lam, allow = _lam_at(P, cs, sn)
        # at the vertex: Q there exceeds its minimum by a (c - c_v)^2, c
        # within 8 u + 4 u |c_v| of the exact vertex (the quotient and the
        # square root): relative to Q >= T_min^2 (T_min the product of dist)
        tmin = P["tmin"]
        allow[:, 6] += 0.5 * (np.abs(a) * (12.0 * _U) ** 2) / (tmin * tmin) * (1.0 + 1e-6)
        pos = lam - allow > 0
        neg = lam + allow < 0
        sgn = pos.astype(np.int8) - neg.astype(np.int8)
        s0, spi = sgn[:, 0], sgn[:, 1]
        s1m, s2m, s1p, s2p = sgn[:, 2], sgn[:, 3], sgn[:, 4], sgn[:, 5]
        # no boundary: lambda > 0 on the whole circle (its minimum over
        # cos theta at the vertex or an end), every crossing counts
        empty = ~one & ~two & pos[:, 0] & pos[:, 1] & pos[:, 6] & np.isfinite(tmin)
        phi1, phi2 = np.arccos(c1), np.arccos(c2)
        good = (one | two) & (s0 != 0) & (spi != 0)
        good &= (s1m == s0) & (s1p == -s0)
        good &= np.where(one, spi == s1p, (s2m == s1p) & (s2p == -s1p) & (spi == s2p))
        good &= (phi1 > 2.0 * dl) & np.where(
            one, phi1 < np.pi - 2.0 * dl, (phi2 < np.pi - 2.0 * dl) & (phi2 - phi1 > 4.0 * dl))
        # chi_0 = arg (T(R) / b): T(R) = prod (R - r_i) is negative by its real
        # roots above R (a disc about a real centre holds a real root; a pair's
        # factor is |R - r|^2 > 0)
        above = np.zeros(m, dtype=np.int64)
        err = P["eta_chi"] + 1e-12 * ((e + nT) * np.pi + 10.0) + e * dl
        for i in range(dT):
            above += (r[:, i].imag == 0) & (r[:, i].real > R)
            err = err + ((d[:, i] + 8.0 * _U * (R + ar[:, i])) * (1.0 + 1e-9)
                         + R * dl) / dist[:, i]
        chi0 = np.where((above % 2 == 1) != (P["argb"] != 0), np.pi, 0.0)
        x1 = _chi(P, c1, s1, phi1, chi0)
        x2 = _chi(P, c2, s2, phi2, chi0)
        good &= np.isfinite(err)

        def off(x):  # distance to the nearest odd multiple of pi
            # (x - pi) mod 2 pi by floor (np.mod costs ~18 ns an element
            # here): its rounding, below 1e-13 for |x| <= 1e3, is inside the
            # 1e-12 ((e + n_T) pi + 10) of err
            y = x - np.pi
            y = y - (2.0 * np.pi) * np.floor(y / (2.0 * np.pi))
            return np.pi - np.abs(y - np.pi)

        good &= (off(x1) > err) & (~two | (off(x2) > err))

        def J(x):
            return np.floor((x - np.pi) / (2.0 * np.pi))

        chipi = chi0 + (e + nT) * np.pi
        last = np.where(one, x1, x2)
        tot = np.where(s0 < 0, J(x1) - J(2.0 * chi0 - x1), 0.0)
        tot += np.where(spi < 0, J(2.0 * chipi - last) - J(last), 0.0)
        tot += np.where(two & (s1p < 0), 2.0 * (J(x2) - J(x1)), 0.0)
        good &= np.isfinite(tot)
    if _prof._REC is not None:
        _prof.work("f", 4 * m * dT + 6 * m, 4 * dT + 6)
        _prof.work("r", (60 + 20 * dT) * m, 60 + 20 * dT)
    ok[:] = good | empty
    lost[good] = tot[good].astype(np.int64)
    return lost, ok
