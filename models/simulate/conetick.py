"""Per-tick helpers of the cone's generic tick loop
(:func:`models.simulate.rcmloop._run_rcm`): the same operations as the
functions it called before, in the same order, so bitwise the same numbers,
with fewer numpy calls.

* :class:`_ConeGeometry`: the tool axis (:func:`models.tasks.tool_axis`),
  the cone error (``RcmCone.cone_error``), the azimuthal unit vector, the
  scaled error vector ``z x n`` (``RcmCone.error_vector``) and the joint
  rates (:func:`models.tasks.euler_xyz_rates`) of one tick, with
  ``sin``/``cos`` of the two joint angles and ``|z_xy|`` formed once
  (each function formed them again: the same values);
* :class:`_ConeLaw`: eq. (8) with eq. (11) for the cone's constant
  direction (:func:`models.fixture._velocity_single` with its terms), its
  degenerate-direction guards settled for the tick by the sufficient test
  of :class:`models.simulate.fast._LawBlock`.

Constants enter the ufuncs as 0-d arrays (:func:`models.simulate.core._c0`:
the same values, so the same IEEE operations).  The loop uses them only
while the functions they stand for are the package's own (a replaced
``_velocity_single``, ``tool_axis`` or cone method keeps the generic
calls).
"""

from __future__ import annotations

import math

import numpy as np

from ..fixture import _EPS, _last, _velocity_single
from .core import _all, _c0
from .fast import _HUGE, _TINY

__all__ = []

#: einsum's subscripts in models.fixture._dot_c for three components
_DOT = "...i,...i->..."


class _ConeGeometry:
    """The cone's per-tick geometry from the joint angles ``t1``, ``t2``
    (see the module docstring); ``tick`` returns ``(zx, zy, zz, e, rho,
    okr, ephi)`` and keeps ``sin``/``cos`` of the angles for ``rates``."""

    def __init__(self, cone, B):
        self.half = _c0(cone.half_angle)
        # RcmCone.closest_direction's sin/cos of the half-angle (math.sin,
        # math.cos), as 0-d arrays
        self.sg = _c0(math.sin(cone.half_angle))
        self.cg = _c0(math.cos(cone.half_angle))
        self.zero, self.one = _c0(0.0), _c0(1.0)
        self.pi, self.twopi = _c0(math.pi), _c0(2 * math.pi)
        self.B = B

    def tick(self, t1, t2):
        """Tool axis, cone error, ``|z_xy|``, ``|z_xy| > 0`` and the
        azimuthal unit vector ``e_z x e_r`` (a new (3, B) array)."""
        c1, s1 = np.cos(t1), np.sin(t1)
        c2, s2 = np.cos(t2), np.sin(t2)
        self.c1, self.s1, self.c2, self.s2 = c1, s1, c2, s2
        # tool_axis: (sin t2 + 0 t1, -sin t1 cos t2, cos t1 cos t2)
        zx = np.multiply(self.zero, t1)
        np.add(s2, zx, out=zx)
        zy = np.negative(s1)
        zy *= c2
        zz = c1 * c2
        # cone_error: atan2(hypot(zx, zy), zz) - gamma
        rho = np.hypot(zx, zy)
        e = np.arctan2(rho, zz)
        e -= self.half
        okr = rho > 0
        ephi = np.zeros((3, self.B))
        if _all(okr):  # the np.where of the generic loop select every member
            np.negative(zy, out=ephi[0])
            np.divide(ephi[0], rho, out=ephi[0])
            np.divide(zx, rho, out=ephi[1])
        else:
            ephi[0] = np.where(okr, -zy / np.where(okr, rho, 1.0), 0.0)
            ephi[1] = np.where(okr, zx / np.where(okr, rho, 1.0), 1.0)
        return zx, zy, zz, e, rho, okr, ephi

    def unwrap(self, az, az_prev):
        """``(az - az_prev + pi) % (2 pi) - pi`` (a new array)."""
        w = az - az_prev
        w += self.pi
        np.remainder(w, self.twopi, out=w)
        w -= self.pi
        return w

    def error_vector(self, zx, zy, zz, rho, okr, ephi, out):
        """``RcmCone.error_vector(zx, zy, zz)`` into ``out`` (3, B):
        ``z x n``, ``n = (sg cphi, sg sphi, cg + 0 cphi)`` with ``cphi`` the
        azimuthal vector's second component (the same expression)."""
        cphi = ephi[1]
        if _all(okr):
            sphi = zy / rho
        else:
            sphi = np.where(okr, zy / np.where(okr, rho, 1.0), 0.0)
        nx = np.multiply(self.sg, cphi)
        ny = np.multiply(self.sg, sphi)
        nz = np.multiply(self.zero, cphi)
        np.add(self.cg, nz, out=nz)
        np.multiply(zy, nz, out=out[0])
        out[0] -= zz * ny
        np.multiply(zz, nx, out=out[1])
        out[1] -= zx * nz
        np.multiply(zx, ny, out=out[2])
        out[2] -= zy * nx
        return out

    def rates(self, wx, wy, wz):
        """``euler_xyz_rates(t1, t2, wx, wy, wz)`` of the last ``tick``."""
        c1, s1 = self.c1, self.s1
        r2 = c1 * wy
        r2 += s1 * wz
        r3 = c1 * wz
        r3 -= s1 * wy
        r3 /= self.c2
        r1 = wx - self.s2 * r3
        return r1, r2, r3


class _ConeLaw:
    """Eq. (8) with eq. (11) for one tick of forces ``f`` (3, B) along the
    cone's constant unit direction ``du`` (3, B): the operations of
    :func:`models.fixture._velocity_single` with ``terms`` in the same
    order, the dot products by ``einsum`` on the same component-last copies
    (:func:`models.fixture._dot_c`; that of ``du`` formed once).

    Its guards (``D_g = 0`` where ``||D_g|| <= 3 eps ||f|| ((1 - k_d) + k_d
    ||u||)``, the zero-safe divisions of ``unit(D_g)``) are the identity when
    every ``max_i |D_g_i|`` exceeds ``4 eps max ||f|| max((1 - k_d) + k_d
    ||u||)`` and ``1e-150``, both maxima below ``1e150``: the rounded norm is
    at least ``max_i |D_g_i| (1 - eps)`` (the rounded sum of squares is at
    least its largest term, which does not underflow), above the rounded
    threshold (``4 (1 - 2 eps) > 3 (1 + eps)^2``); the divisor ``max_i
    |D_g_i|`` is positive and the normalised norm is at least 1 (NaN fails
    the comparisons).  A tick that fails the test goes through
    ``_velocity_single`` itself; so do terms of another direction.
    """

    def __init__(self, du, c, ct, kd):
        self.du, self.du_last = du, _last(du)
        self.c, self.ct, self.kd = c, ct, kd
        self._kb = self._kbmax = None
        self._f = self._terms = self._gu = None

    def dg_unit(self, f, terms):
        """``models.controller._dg_unit(f, ., k_d, terms)`` (the unit
        ``D_g``, zero where it vanishes): the law's own when the last call
        had these ``f`` and ``terms`` (the same objects, not changed since:
        the loop does not write to them) and took the fast path (the same
        operations; no member vanishes there), else ``_dg_unit`` itself."""
        if self._gu is not None and f is self._f and terms is self._terms:
            return self._gu
        from ..controller import _dg_unit

        return _dg_unit(f, self.du, self.kd, terms)

    def __call__(self, f, terms):
        du, uK, k1, kb = terms
        self._f, self._terms, self._gu = f, terms, None
        if du is not self.du:
            return _velocity_single(f, du, self.c, self.ct, self.kd, terms)
        if kb is not self._kb:
            self._kb, self._kbmax = kb, float(np.maximum.reduce(kb))
        kbmax = self._kbmax
        fl = _last(f)
        fD = du * np.einsum(_DOT, self.du_last, fl)       # [D] f
        p = f * f                                          # ||f||, _norm_c
        fn = p[0]
        np.add(fn, p[1], out=fn)
        np.add(fn, p[2], out=fn)
        np.sqrt(fn, out=fn)
        g = k1 * fD
        g += (self.kd * fn) * uK                           # D_g, eq. (11)
        ag = np.abs(g)                                     # unit(D_g), _unit_c
        amax = np.maximum(ag[0], ag[1])
        np.maximum(amax, ag[2], out=amax)
        fmax = float(np.maximum.reduce(fn))
        thr = max(4.0 * _EPS * fmax * kbmax, _TINY)
        if not (fmax < _HUGE and kbmax < _HUGE
                and float(np.minimum.reduce(amax)) > thr):
            return _velocity_single(f, du, self.c, self.ct, self.kd, terms)
        ds = g / amax
        p = ds * ds
        nrm = p[0]
        np.add(nrm, p[1], out=nrm)
        np.add(nrm, p[2], out=nrm)
        np.sqrt(nrm, out=nrm)
        gu = np.divide(ds, nrm, out=ds)
        self._gu = gu                                      # unit D_g, kept
        fD = gu * np.einsum(_DOT, _last(gu), fl)           # [D_g] f
        v = f - fD
        v *= self.ct
        v += fD
        v *= self.c
        return v                                           # eq. (8)
