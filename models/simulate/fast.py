"""The path task's frame loop: one camera frame (two when the sensor latency
is at least one frame) per pass, bitwise the generic tick loop of
:mod:`models.simulate.core` (see ``models.simulate.run._FAST_PATH``)."""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..fixture import _EPS, _frame_terms, _velocity_single
from ..tasks import SinePath
from ..users import _HumanSignals
from .core import (_TOL_FACTOR, _all, _any, _batch_status, _c0, _camera_reading, _end_time,
                   _guess, _held_frame, _noise_draws, _path_closest, _path_result,
                   _start_state)
from .results import _Recorder

__all__ = []

# --------------------------------------------------------------------------
# path task, fast frame loop
# --------------------------------------------------------------------------
# The common configurations - the perfect user or an operator who sees the
# display (the benchmark, the paper's tables), no velocity lag, records at
# frame ticks - run through _run_path_frames: one camera frame of N ticks per
# loop pass (the operator's law over two frames), on preallocated buffers
# (out= arguments, no temporaries in the law), with exactly the elementwise
# operations of _run_path in the same order, so that the results are bitwise
# those of the generic loop (tests compare the two).  An operator who sees the
# true error, or has arm impedance, needs the true closest point every tick
# and stays in the generic loop.  Set models.simulate.run._FAST_PATH to
# False to force it.
# Below this the squares of the law's direction can underflow; the fast law
# leaves such blocks to the generic one (models.fixture._velocity_single).
_TINY = 1e-150
# ... and below this |f| and (1 - k_d) + k_d ||u|| keep D_g finite
_HUGE = 1e150


def _dg_into(f, p, g, a, fn, k1, kd, du, uK, views=None):
    """Eq. (11) on work arrays, the operations of
    :func:`models.fixture._velocity_single` (component-first, same order):
    ``g = (1 - k_d) [D] f + k_d ||f|| <D> u`` (``k1 = 1 - k_d``, ``du`` the
    direction ``D`` and ``uK`` the term ``<D> u``, broadcast against the
    forces), ``fn = ||f||``, ``a = max_i |D_g_i|`` (``p`` scratch).
    ``views``: ``(f, p, g, a)`` reshaped so that ``du`` and ``uK``
    broadcast over a frame axis (:class:`_LawBlock` with ``frames > 1``);
    the same arrays when omitted."""
    f4, p4, g4, a4 = (f, p, g, a) if views is None else views
    np.multiply(du, f4, p4)
    np.add(p[0], p[1], a)                # D . f
    np.multiply(du, a4, g4)              # [D] f
    np.multiply(k1, g, g)
    np.multiply(f, f, p)
    np.add(p[0], p[1], fn)
    np.sqrt(fn, fn)                      # ||f||
    np.multiply(kd, fn, a)
    np.multiply(a4, uK, p4)
    np.add(g, p, g)                      # D_g, eq. (11)
    np.abs(g, p)
    np.maximum(p[0], p[1], out=a)        # max |D_g_i|


def _velocity_into(f, p, g, a, fn, c, ct, out):
    """Eq. (8) from :func:`_dg_into`'s arrays, once the block test has
    passed (every guard the identity): ``D_g`` normalised (by its largest
    component, then its norm), ``v = c ([D_g] f + c_tau (f - [D_g] f))``
    into ``out``, returned; ``g``, ``p``, ``a``, ``fn`` are overwritten."""
    np.divide(g, a, g)
    np.multiply(g, g, p)
    np.add(p[0], p[1], fn)
    np.sqrt(fn, fn)
    np.divide(g, fn, g)                  # unit D_g
    np.multiply(g, f, p)
    np.add(p[0], p[1], a)
    np.multiply(g, a, p)                 # [D_g] f
    np.subtract(f, p, out)
    np.multiply(out, ct, out)
    np.add(out, p, out)
    np.multiply(out, c, out)             # eq. (8)
    return out


class _LawBlock:
    """Eq. (8) with eq. (11) on ``(2, n, B)`` force blocks, one direction
    held over the block: the operations of
    :func:`models.fixture._velocity_single` (component-first, same order)
    on preallocated buffers.

    Its degenerate-direction guards (``D_g = 0`` where ``||D_g||`` is below
    ``2 eps ||f|| ((1 - k_d) + k_d ||u||)``, zero-safe divisions) are
    settled for the whole block by one sufficient test: when every
    ``max_i |D_g_i|`` exceeds ``4 eps max ||f|| max((1 - k_d) + k_d ||u||)``
    and ``1e-150`` (no underflow of the squares), and both maxima are below
    ``1e150`` (finite, so ``D_g`` is finite), ``||D_g||`` (rounded) exceeds
    every zero threshold, the divisor ``max_i |D_g_i|`` is positive and the
    normalised norm is ``>= 1``: every guard is then the identity (NaN
    fails the comparisons).  A block that fails the test (never seen in
    practice) goes through ``_velocity_single`` itself.
    """

    def __init__(self, n, B, c, ct, kd):
        self.c, self.ct, self.kd = c, ct, kd
        self.k1 = 1.0 - kd  # as models.fixture._frame_terms
        # two (2, n, B) and two (n, B) work arrays, reused as the law goes
        self.p = np.empty((2, n, B))
        self.g = np.empty((2, n, B))
        self.a = np.empty((n, B))
        self.fn = np.empty((n, B))

    def __call__(self, f, terms, out, frames=1):
        """Velocities of the forces ``f`` (2, m, B) into ``out`` (2, m, B).

        ``terms = _frame_terms(D, u, k_d)`` of the block's direction, or with
        ``frames > 1`` the terms of ``frames`` consecutive frames of
        ``m / frames`` ticks each, stacked on a frame axis (``(2, frames,
        B)`` for ``D`` and ``<D> u``, ``(frames, B)`` for the last).
        """
        m = f.shape[1]
        n = m // frames
        p, g, a, fn = self.p[:, :m], self.g[:, :m], self.a[:m], self.fn[:m]
        du, uK, kb = terms[0], terms[1], terms[3]
        if frames == 1:
            du4, uK4, f4, p4, g4, a4 = du[:, None], uK[:, None], f, p, g, a
        else:  # (2, frames, n, B) views, the frame's terms broadcast over n
            B = f.shape[2]
            du4, uK4 = du[:, :, None], uK[:, :, None]
            f4, p4, g4 = (x.reshape(2, frames, n, B) for x in (f, p, g))
            a4 = a.reshape(frames, n, B)
        _dg_into(f, p, g, a, fn, self.k1, self.kd, du4, uK4, (f4, p4, g4, a4))
        fmax, kbmax = float(fn.max()), float(kb.max())
        thr = max(4.0 * _EPS * fmax * kbmax, _TINY)
        if not (fmax < _HUGE and kbmax < _HUGE and a.min() > thr):
            for i in range(frames):
                t = slice(i * n, (i + 1) * n)
                ti = (du[:, None], uK[:, None], terms[2], kb) if frames == 1 \
                    else (du[:, i, None], uK[:, i, None], terms[2], kb[i])
                out[:, t] = _velocity_single(f[:, t], ti[0], self.c, self.ct,
                                             self.kd, ti)
            return out
        return _velocity_into(f, p, g, a, fn, self.c, self.ct, out)


class _LawTick:
    """:class:`_LawBlock` for one tick of forces ``f`` (2, B): the same
    operations in the same order on (2, B) arrays, with the gains tiled to
    (2, B) once and each per-member factor of a product or quotient with a
    (2, B) array (``D . f``, ``k_d ||f||``, ``max |D_g_i|``, ``||D_g||``,
    ``D_g . f``) written into both rows of a (2, B) buffer before it (the
    same numbers, so the same IEEE operations, without the ufuncs'
    broadcasting: a (2, B) x (B,) call costs about 2.3 us against 0.9 us
    for (2, B) x (2, B) at B = 24), the ``max (1 - k_d) + k_d ||u||`` of the
    block test kept while the terms are those of the same frame, and the
    degenerate blocks through :func:`models.fixture._velocity_single`
    itself.  Returns a new array each call (the servo delay line keeps
    it)."""

    def __init__(self, B, c, ct, kd):
        self.c, self.ct, self.kd = c, ct, kd
        tile = lambda v: np.array(np.broadcast_to(v, (2, B)), dtype=float)  # noqa: E731
        self.c2, self.ct2 = tile(c), tile(ct)
        self.k1 = 1.0 - kd  # as models.fixture._frame_terms
        self.k12 = tile(self.k1)
        self.p, self.g = np.empty((2, B)), np.empty((2, B))
        # the per-member factors in both rows: a (2, B) buffer and its rows
        self.w = np.empty((2, B))
        self.w0, self.w1 = self.w[0], self.w[1]
        self.fn = np.empty((2, B))
        self.fn0, self.fn1 = self.fn[0], self.fn[1]
        self.p0, self.p1 = self.p[0], self.p[1]
        self.amax = np.empty(B)
        self._terms = self._kbmax = None

    def __call__(self, f, terms):
        p, g, w, w0, w1, fn, fn0 = self.p, self.g, self.w, self.w0, self.w1, self.fn, self.fn0
        p0, p1 = self.p0, self.p1
        du, uK, kb = terms[0], terms[1], terms[3]
        if terms is not self._terms:
            self._terms, self._kbmax = terms, float(np.maximum.reduce(kb))
        kbmax = self._kbmax
        # _dg_into: D_g = (1 - k_d) [D] f + k_d ||f|| <D> u
        np.multiply(du, f, p)
        np.add(p0, p1, w0)                   # D . f
        w1[...] = w0
        np.multiply(du, w, g)                # [D] f
        np.multiply(self.k12, g, g)
        np.multiply(f, f, p)
        np.add(p0, p1, fn0)
        np.sqrt(fn0, fn0)                    # ||f||
        np.multiply(self.kd, fn0, w0)
        w1[...] = w0
        np.multiply(w, uK, p)
        np.add(g, p, g)                      # D_g, eq. (11)
        np.abs(g, p)
        a = np.maximum(p0, p1, out=self.amax)  # max |D_g_i|
        fmax = float(np.maximum.reduce(fn0))
        thr = max(4.0 * _EPS * fmax * kbmax, _TINY)
        if not (fmax < _HUGE and kbmax < _HUGE
                and float(np.minimum.reduce(a)) > thr):
            return _velocity_single(f, du, self.c, self.ct, self.kd, terms)
        # _velocity_into: v = c ([D_g] f + c_tau (f - [D_g] f)), unit D_g
        w0[...] = a
        w1[...] = a
        np.divide(g, w, g)
        np.multiply(g, g, p)
        np.add(p0, p1, fn0)
        np.sqrt(fn0, fn0)
        self.fn1[...] = fn0
        np.divide(g, fn, g)                  # unit D_g
        np.multiply(g, f, p)
        np.add(p0, p1, w0)
        w1[...] = w0
        out = np.empty(f.shape)
        np.multiply(g, w, p)                 # [D_g] f
        np.subtract(f, p, out)
        np.multiply(out, self.ct2, out)
        np.add(out, p, out)
        np.multiply(out, self.c2, out)       # eq. (8)
        return out


class _SineClosest:
    """:meth:`models.tasks.SinePath._solve` for the simulator's frame loop:
    the same operations in the same order (so the same bits), with fewer
    numpy calls.

    The certificate of a unique root (``bound < 1`` of ``_solve``) is first
    tried for the whole batch at once with an upper bound of every member's
    ``bound`` (``A k^2 (max |dy1| + 2 A k max r1)``, the two ``min(., 1)``
    factors replaced by 1, with a relative margin of 1e-9 for rounding); the
    Halley iteration then skips, for a step where every member lands inside
    its bracket and within the step tolerance, the members' masks, and is
    otherwise ``SinePath._halley`` verbatim.  A batch whose upper bound
    fails is solved by ``SinePath._solve`` itself.

    The constants enter the ufuncs as 0-d float64 arrays (:func:`_c0`: the
    same values, so the same IEEE operations), ``2 x`` is written ``x + x``
    (exact either way), the brackets are updated in place (``np.copyto``
    with the same selection as ``np.where``) and the batch tests on boolean
    arrays read their bytes (:func:`_all`, :func:`_any`).
    """

    def __init__(self, geom, tol, max_iter=100):
        self.geom, self.tol, self.max_iter = geom, tol, max_iter
        A, k = geom.amplitude, geom.wavenumber
        self.A, self.k = A, k
        self.Ak, self.Ak2, self.Ak3 = A * k, A * k * k, A * k ** 3
        self.Akk, self.A2k, self.A3 = A * k * k, 2.0 * A * k, 3.0 * A
        self.small = math.sqrt(tol * geom.wavelength)
        # the same numbers as 0-d arrays (see the class docstring)
        self._A, self._k, self._Ak, self._Ak2, self._Ak3, self._A3 = (
            _c0(v) for v in (A, k, self.Ak, self.Ak2, self.Ak3, self.A3))
        self._small, self._tol = _c0(self.small), _c0(tol)
        self._0, self._half, self._1 = _c0(0.0), _c0(0.5), _c0(1.0)
        self._6, self._24 = _c0(6.0), _c0(24.0)

    def __call__(self, px, py, x1):
        A_, one = self._A, self._1
        kx1 = np.multiply(self._k, x1)      # k x1
        s1 = np.sin(kx1)
        dy1 = np.multiply(A_, s1)           # A s1 - py
        dy1 -= py
        dx1 = x1 - px
        r1 = dx1 * dx1
        r1 += dy1 * dy1
        np.sqrt(r1, r1)
        # every member's bound < 1 (see SinePath.closest); max |dy1|, the
        # max(max dy1, -min dy1) of SinePath's test in one reduction
        dym = float(np.maximum.reduce(np.abs(dy1)))
        upper = self.Akk * (dym + self.A2k * float(np.maximum.reduce(r1))) \
            * (1.0 + 1e-9)
        if not upper < 1.0 - 1e-9:
            return self.geom._solve(px, py, x1, self.tol)
        lo, hi = px - r1, px + r1
        c1 = np.cos(kx1)
        with np.errstate(divide="ignore", invalid="ignore"):
            x, sx, cx = self._halley(px, py, lo, hi, x1, s1, c1, dy1, dx1)
        slope = np.multiply(self._Ak, cx)
        tx = slope * slope
        tx += one
        np.sqrt(tx, tx)
        np.divide(one, tx, tx)
        ty = slope * tx
        sy = np.multiply(A_, sx)
        err = py - sy
        err *= tx
        e2 = px - x
        e2 *= ty
        err -= e2
        return x, x.copy(), sy, tx, ty, err

    def _halley(self, px, py, a, b, x, s, c, dy0=None, dx0=None):
        # dy0 = A s - py and dx0 = x - px at the start, if already known
        # (dx0 is overwritten); the brackets a and b are updated in place
        # (callers pass arrays of their own)
        A, k, Ak, Ak2, Ak3, A3 = (self._A, self._k, self._Ak, self._Ak2,
                                  self._Ak3, self._A3)
        small, tol, zero, one = self._small, self._tol, self._0, self._1
        done = None  # no member done yet
        any_done = False
        xe, se, ce = x, s, c
        for it in range(self.max_iter):
            if it:
                kx = np.multiply(k, x)
                s, c = np.sin(kx), np.cos(kx)
                if any_done:  # the evaluation at which each member converged
                    xe = np.where(done, xe, x)
                    se = np.where(done, se, s)
                    ce = np.where(done, ce, c)
                else:
                    xe, se, ce = x, s, c
            akc = np.multiply(Ak, c)
            if it == 0 and dy0 is not None:
                dy, phi = dy0, dx0
            else:
                dy = np.multiply(A, s)
                dy -= py
                phi = x - px
            t = akc * dy
            phi += t
            dphi = np.multiply(akc, akc)
            dphi += one
            np.multiply(Ak2, s, t)
            t *= dy
            dphi -= t
            # ddphi = -(Ak3 c)(3 A s + dy); phi ddphi enters the
            # denominator as + phi (Ak3 c)(3 A s + dy) (sign flips are exact)
            q = np.multiply(A3, s)
            q += dy
            np.multiply(Ak3, c, t)
            q *= t
            q *= phi
            np.copyto(a, x, where=np.less(phi, zero))     # a = where(phi < 0, x, a)
            np.copyto(b, x, where=np.greater(phi, zero))  # b = where(phi > 0, x, b)
            num = phi + phi                  # 2 phi (exact)
            num *= dphi
            den = dphi + dphi                # 2 dphi (exact)
            den *= dphi
            den += q
            num /= den
            xn = x - num
            ok = xn >= a
            ok &= xn <= b
            step = xn - x
            np.abs(step, step)
            conv = np.less_equal(step, small)  # |step| <= small
            if _all(ok):
                if _all(conv):  # max |step| <= small (False with a NaN)
                    conv = None  # every member converged
                else:
                    conv |= (b - a) <= tol
                xnew = xn
            else:
                conv &= ok
                conv |= (b - a) <= tol
                mid = a + b
                mid *= self._half
                xnew = np.where(ok, xn, mid)
            x = np.where(done, x, xnew) if any_done else xnew
            if conv is None:
                break
            done = conv if done is None else (done | conv)
            if _all(done):
                break
            any_done = _any(done)
        # sin and cos at the final x from the last evaluation at xe
        bb = x - xe
        bb *= k
        b2 = bb * bb
        cb = b2 / self._24
        np.subtract(self._half, cb, cb)
        cb *= b2
        np.subtract(one, cb, cb)
        sb = b2 / self._6
        np.subtract(one, sb, sb)
        sb *= bb
        sf = se * cb
        t = ce * sb
        sf += t
        cf = ce * cb
        np.multiply(se, sb, t)
        cf -= t
        # bb > 1e-3 or bb < -1e-3 somewhere (max |bb|: NaN propagates)
        if float(np.maximum.reduce(np.abs(bb))) > 1e-3:
            far = np.abs(bb) > 1e-3
            sf = np.where(far, np.sin(k * x), sf)
            cf = np.where(far, np.cos(k * x), cf)
        return x, sf, cf


class _FrameTerms:
    """:func:`models.fixture._frame_terms` of a frame's direction ``D``
    (2, B) and error vector ``u`` (2, B) on preallocated buffers (the same
    operations; valid until the next call).  The zero-safe divisions of
    ``unit(D)`` are the identity when every ``max_i |D_i|`` is positive and
    finite (the normalised norm is then ``>= 1``); otherwise the call goes to
    ``_frame_terms`` itself."""

    def __init__(self, B, k_d, du=None, uK=None, kb=None):
        # B: the batch shape, an int or a tuple ((frames, B) for the terms
        # of several frames at once; the gains broadcast over the last axis)
        shape = (B,) if isinstance(B, numbers.Integral) else tuple(B)
        self.kd, self.k1 = k_d, 1.0 - k_d
        self.p = np.empty((2,) + shape)
        self.du = np.empty((2,) + shape) if du is None else du
        self.uK = np.empty((2,) + shape) if uK is None else uK
        self.kb = np.empty(shape) if kb is None else kb
        self.amax, self.nrm, self.dot = (np.empty(shape) for _ in range(3))

    def __call__(self, D, u):
        p, du = self.p, self.du
        np.abs(D, p)
        amax = np.maximum(p[0], p[1], out=self.amax)
        if not (amax.min() > 0.0 and amax.max() < math.inf):
            r = _frame_terms(D, u, self.kd)
            self.du[...], self.uK[...], self.kb[...] = r[0], r[1], r[3]
            return self.du, self.uK, self.k1, self.kb
        np.divide(D, amax, du)
        np.multiply(du, du, p)
        nrm = np.add(p[0], p[1], self.nrm)
        np.sqrt(nrm, nrm)
        np.divide(du, nrm, du)               # unit D
        np.multiply(du, u, p)
        dot = np.add(p[0], p[1], self.dot)
        uK = np.multiply(du, dot, self.uK)
        np.subtract(u, uK, uK)               # <D> u
        np.multiply(u, u, p)
        kb = np.add(p[0], p[1], self.kb)
        np.sqrt(kb, kb)
        np.multiply(self.kd, kb, kb)
        np.add(self.k1, kb, kb)              # (1 - k_d) + k_d ||u||
        return du, uK, self.k1, kb


class _PushSignal:
    """:meth:`models.users._HumanSignals.next_push` (the same operations)
    on preallocated buffers; the returned push is valid until the next
    call."""

    def __init__(self, sig):
        self.var = sig.model.push_variation
        self.coef = self.var * math.sqrt(2.0 / 3.0)
        self.force = sig.force
        self.x, self.x1 = sig._px.copy(), sig._px1.copy()
        self.c2 = sig._pc2
        self.spare = np.empty_like(self.x)
        self.out = np.empty_like(self.force)

    def __call__(self):
        if self.var == 0:
            return self.force
        x, out = self.x, self.out
        np.add(x[0], x[1], out)
        out += x[2]                              # sum of the three sinusoids
        new = np.multiply(self.c2, self.x1, self.spare)
        new -= x
        self.x, self.x1, self.spare = self.x1, new, x
        np.multiply(self.coef, out, out)
        out += 1.0
        np.maximum(out, 0.0, out=out)
        return np.multiply(self.force, out, out)


class _PairInputs:
    """The inputs of a two-frame law block of :func:`_run_path_frames`
    (the displayed operator's forces and the fixture terms of both frames),
    built with the per-frame operations of its one-frame loop on arrays
    that stack the two frames (``(2, 2, B)``: component, frame, member), so
    with half the numpy calls and bitwise the same numbers.

    Within a full frame the displayed error changes once, ``dh mod N``
    ticks in (``_display_force``), so each frame splits into the same two
    sub-blocks ``[0, r)`` and ``[r, N)`` (one when ``r = 0``).
    """

    def __init__(self, B, N, dh, kd, Kh, s_err, trem, ta, tb):
        self.N, self.dh, self.Kh, self.s_err, self.trem = N, dh, Kh, s_err, trem
        self.ta, self.tb = ta[:N], tb[:N]
        self.taN, self.tbN, self.taN1, self.tbN1 = ta[N], tb[N], ta[N + 1], tb[N + 1]
        r = dh % N
        self.subs = ((0, r), (r, N)) if r else ((0, N),)
        self.Dt, self.u, self.pD, self.fb = (np.empty((2, 2, B)) for _ in range(4))
        self.ef, self.w, self.eh, self.mh = (np.empty((2, B)) for _ in range(4))
        self.C2, self.S2 = np.empty((2, 2, B)), np.empty((2, 2, B))
        self.DU, self.UK, self.KB = np.empty((2, 2, B)), np.empty((2, 2, B)), \
            np.empty((2, B))
        self.terms = _FrameTerms((2, B), kd, self.DU, self.UK, self.KB)

    @staticmethod
    def _frames(x, N):
        """``x[:, :2 N]`` (2, 2 N, B) as a (2, 2, N, B) view (never a copy)."""
        v = x[:, :2 * N].reshape(x.shape[0], 2, N, x.shape[2])
        if not np.shares_memory(v, x):
            raise RuntimeError("two-frame view of a block is a copy")
        return v

    def __call__(self, k, j, L, ring_t, ring_e, R, pre_t, next_push, S, C,
                 tblk, tb2, fblk):
        """Fill ``fblk[:, :2 N]`` with the forces of frames ``j``, ``j + 1``
        (ticks ``k .. k + 2 N - 1``) and the terms with their fixture
        inputs; returns the tremor state after the block."""
        N, dh, Dt, ef = self.N, self.dh, self.Dt, self.ef
        for i in range(2):
            jf = j + i - L
            if jf >= 0:
                Dt[:, i] = ring_t[jf % R]
                ef[i] = ring_e[jf % R]
            else:
                Dt[:, i] = pre_t
                ef[i] = 0.0
        # u = s (closest - tool) = -s e n, n = (-ty, tx)
        w, u = self.w, self.u
        np.multiply(self.s_err, ef, w)
        np.multiply(w, Dt[1], u[0])
        np.multiply(w, Dt[0], u[1])
        np.negative(u[1], u[1])
        self.terms(Dt, u)
        pD = self.pD
        np.multiply(next_push(), Dt[:, 0], pD[:, 0])
        np.multiply(next_push(), Dt[:, 1], pD[:, 1])
        f4 = self._frames(fblk, N)
        if self.trem:
            t4, t24 = self._frames(tblk, N), self._frames(tb2, N)
            C2, S2 = self.C2, self.S2
            C2[:, 0], S2[:, 0] = C, S
            S, C = (self.taN * C - self.tbN * S, self.taN1 * C - self.tbN1 * S)
            C2[:, 1], S2[:, 1] = C, S
            np.multiply(self.ta, C2[:, :, None], t4)
            np.multiply(self.tb, S2[:, :, None], t24)
            np.subtract(t4, t24, t4)
            S, C = (self.taN * C - self.tbN * S, self.taN1 * C - self.tbN1 * S)
        eh, mh, fb = self.eh, self.mh, self.fb
        for q0, q1 in self.subs:
            # as _display_force: push along the displayed tangent, -K_h e
            # along its normal, e displayed d_h ticks earlier
            for i in range(2):
                kk = k + i * N + q0
                jh = (kk - dh) // N - L
                if kk >= dh and jh >= 0:
                    eh[i] = ring_e[jh % R]
                else:
                    eh[i] = 0.0
            np.multiply(self.Kh, eh, mh)
            np.multiply(mh, Dt[1], fb[0])
            fb[0] += pD[0]
            np.multiply(mh, Dt[0], fb[1])
            np.subtract(pD[1], fb[1], fb[1])
            if self.trem:
                np.add(fb[:, :, None], t4[:, :, q0:q1], f4[:, :, q0:q1])
            else:
                f4[:, :, q0:q1] = fb[:, :, None]
        return S, C


def _run_path_frames(geom, sensor, user, human, P, timing, n_ticks, stride,
                     bound, rngs, member_rng, bar):
    """:func:`_run_path` one camera frame at a time (see ``_FAST_PATH``).

    With a sensor latency of ``L >= 1`` frames, the fixture inputs of frame
    ``j + 1`` (the measurement of frame ``j + 1 - L``) and the displayed
    error are known at the start of frame ``j``, so the operator's law runs
    over two frames at once (fewer, larger numpy calls; :class:`_PairInputs`
    builds its inputs).  Then the motion of the block's second frame is
    known before that frame is measured, so its measurement and the next
    frame's are one closest-point search of ``2 B`` points (the guesses of
    two frames back, :func:`_guess`); a member that stops at the first of
    the two has its next position and measurement done again.  Everything
    is bitwise the one-frame-at-a-time loop (tests: the generic tick loop).
    """
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    B = P["c"].size
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    tol = _TOL_FACTOR * getattr(geom, "wavelength", 1.0)
    is_human = user == "human"
    noisy = sensor.noise > 0 or sensor.resolution > 0
    pos, start_cp, R, ring_t, ring_e, pre_t, zeroB = _start_state(geom, P, B, L, N, dh)
    cam_cp = true_cp = start_cp
    cam_back = (start_cp, start_cp)  # the closest points of frames j - 2, j - 1
    if isinstance(geom, SinePath):
        sine = _SineClosest(geom, tol)

        def closest(px, py, guess):
            return sine(px, py, guess)
    else:
        def closest(px, py, guess):
            return _path_closest(geom, px, py, guess, tol)
    M = 2 if is_human and L >= 1 else 1  # frames per law block
    frame_terms = _FrameTerms(B, kd)  # of a one-frame block
    sig = None
    if is_human:
        sig = _HumanSignals(human, F, 2, T, rngs, member_rng)
        sig.start_push(N * T)
        trem = human.tremor > 0
        S, C = sig.trem_x0.copy(), sig.trem_x1.copy()
        ta, tb = sig.tremor_tables(N)
        law = _LawBlock(M * N, B, c, ct, kd)
        next_push = _PushSignal(sig)
        pD = np.empty((2, B))
        f_base = np.empty((2, B))
        m_h = np.empty(B)
        tblk, tb2 = law.g, law.p  # free until the law runs
    if M == 2:  # the inputs of a two-frame block, built for both at once
        pair = _PairInputs(B, N, dh, kd, Kh, s_err, trem, ta, tb)
    chunk = N * max(1, 2048 // N)
    noise = cam_noise = None
    # applied velocities: V[:, :d] the last d commands before the block,
    # V[:, d:] the block's
    V = np.zeros((2, d + M * N, B))
    fblk = V[:, d:]  # the block's forces, then (in place) its velocities
    frec = flast = None
    acc = np.empty((N + 1, 2, B))
    active, all_active, diverged, div_time, done, end_time = _batch_status(B)
    prev_s = np.full(B, geom.start)
    end = geom.end
    rec = _Recorder(n_ticks, stride, B, 2, 2, pad=1)
    u = np.empty((2, B))
    w = np.empty(B)
    f = np.zeros((2, B))
    k_stop = n_ticks
    k = 0
    o = 0         # offset of this frame in its law block (ticks)
    n_blk = 0     # ticks of the current law block
    # measurements of two frames in one search (the second frame of a
    # two-frame block and the next); not with a noisy camera, whose
    # measurement and recorded true error are separate searches
    pair_ok = M == 2 and not noisy
    pending = None  # the next frame's closest point, if already solved
    pos_next = None

    def advance(pos, o, n, mask):
        """The position after ticks ``o .. o + n - 1`` of the block's applied
        velocities (times ``mask``, the active members, if given)."""
        va = V[:, o:o + n]
        if mask is not None:
            va = va * mask
        acc[0] = pos
        np.multiply(T, va.transpose(1, 0, 2), acc[1:n + 1])
        return np.add.reduce(acc[:n + 1], axis=0)

    while True:
        if k % chunk == 0 and k < n_ticks:
            K = min(chunk, n_ticks - k)
            k0 = k
            noise, cam_noise = _noise_draws(K, sig, sensor, N, rngs, member_rng)
        if k % N:  # the run ends between frames (as _run_path: the last
            # record keeps the error of the last frame)
            rec.add(k * T, pos, f, true_cp[5], true_cp[0])
            k_stop = k
            break
        j = k // N
        paired = False
        if pending is not None:  # measured with the previous frame
            cam_cp, pending = pending, None
        elif pair_ok and o == N and n_blk == 2 * N:
            # the second frame of a two-frame block: its motion is known
            # (the block's velocities), so this frame's and the next
            # frame's measurements are one search (the guesses of the two
            # frames back, as _guess; the same numbers, half the calls)
            paired = True
            pos_next = advance(pos, o, N, None if all_active else active)
            g1 = _guess(cam_back[0], pos[0], pos[1])
            g2 = _guess(cam_back[1], pos_next[0], pos_next[1])
            both = closest(np.concatenate([pos[0], pos_next[0]]),
                           np.concatenate([pos[1], pos_next[1]]),
                           np.concatenate([g1, g2]))
            cam_cp = tuple(x[:B] for x in both)
            pending = tuple(x[B:] for x in both)
        else:
            mx, my = _camera_reading(sensor, pos, cam_noise, (k - k0) // N)
            cam_cp = closest(mx, my, _guess(cam_back[0], mx, my))
        cam_back = (cam_back[1], cam_cp)
        slot = j % R
        ring_t[slot, 0], ring_t[slot, 1] = cam_cp[3], cam_cp[4]
        ring_e[slot] = cam_cp[5]
        # divergence and end point (on the measurement); nothing to do
        # when every member is active, within the bound and before the end
        e_now, s_now = cam_cp[5], cam_cp[0]
        if not (all_active and e_now.max() <= bound and e_now.min() >= -bound
                and s_now.max() < end):
            newly_div = active & ~(np.abs(e_now) <= bound)
            if newly_div.any():
                diverged |= newly_div
                div_time[newly_div] = k * T
            newly_end = active & ~newly_div & (s_now >= end)
            if newly_end.any():
                end_time[newly_end] = _end_time(s_now, prev_s, end, k, N, T, B)[newly_end]
                done |= newly_end
            if newly_div.any() or newly_end.any():
                active = ~(diverged | done)
                all_active = bool(active.all())
                if paired:  # members stopped here do not move in this
                    # frame: the next frame's position and measurement again
                    pos_next = advance(pos, o, N, active)
                    pending = closest(pos_next[0], pos_next[1],
                                      _guess(cam_back[0], pos_next[0], pos_next[1]))
        prev_s = s_now
        if o == 0 and k == n_ticks and not is_human:  # the last record's force
            f = F * (ring_t[(j - L) % R] if j >= L else pre_t)
        elif o == 0 and k < n_ticks:  # a new law block: its frames' inputs
            n = min(N, n_ticks - k)
            frames = 2 if (M == 2 and n_ticks - k >= 2 * N
                           and (k + N) % chunk) else 1
            n_blk = frames * N if frames == 2 else n
            if frames == 2:
                S, C = pair(k, j, L, ring_t, ring_e, R, pre_t, next_push,
                            S, C, tblk, tb2, fblk)
            else:  # one frame (its first n ticks)
                Dt, ef = _held_frame(j, L, R, ring_t, ring_e, pre_t, zeroB)
                # u = s (closest - tool) = -s e n, n = (-ty, tx)
                np.multiply(s_err, ef, w)
                np.multiply(w, Dt[1], u[0])
                np.multiply(w, Dt[0], u[1])
                np.negative(u[1], u[1])
                terms = frame_terms(Dt, u)
            if not is_human:
                f = F * Dt
                v_frame = _velocity_single(f, Dt, c, ct, kd, terms)
            elif frames == 1:  # the operator's forces over the frame
                np.multiply(next_push(), Dt, pD)
                if trem:
                    np.multiply(ta[:n], C[:, None], tblk[:, :n])
                    np.multiply(tb[:n], S[:, None], tb2[:, :n])
                    np.subtract(tblk[:, :n], tb2[:, :n], tblk[:, :n])
                    S, C = (ta[n] * C - tb[n] * S, ta[n + 1] * C - tb[n + 1] * S)
                q = 0
                while q < n:  # the displayed error changes where k - d_h = 0 mod N
                    kk = k + q
                    # as _display_force: push along the displayed tangent,
                    # -K_h e along its normal, e displayed d_h ticks earlier
                    jh = (kk - dh) // N - L
                    eh = ring_e[jh % R] if (kk >= dh and jh >= 0) else zeroB
                    np.multiply(Kh, eh, m_h)
                    np.multiply(m_h, Dt[1], f_base[0])
                    f_base[0] += pD[0]
                    np.multiply(m_h, Dt[0], f_base[1])
                    np.subtract(pD[1], f_base[1], f_base[1])
                    q_end = min(n, q + ((dh - kk - 1) % N) + 1)
                    if trem:
                        np.add(f_base[:, None], tblk[:, q:q_end], fblk[:, q:q_end])
                    else:
                        fblk[:, q:q_end] = f_base[:, None]
                    q = q_end
            if is_human:
                fb = fblk[:, :n_blk]
                if noise is not None:
                    fb += noise[k - k0:k - k0 + n_blk].transpose(1, 0, 2)
                # the forces to record: each frame's first and last
                frec = fb[:, ::N].copy()
                flast = fb[:, n_blk - 1 - (frames - 1) * N::N].copy()
                if frames == 2:
                    law(fb, (pair.DU, pair.UK, pair.terms.k1, pair.KB), fb,
                        frames=2)
                else:
                    law(fb, terms, fb)
            else:
                V[:, d:d + n_blk] = v_frame[:, None]
        recording = k % stride == 0
        if recording and noisy:
            true_cp = closest(pos[0], pos[1], _guess(true_cp, pos[0], pos[1]))
        else:
            true_cp = cam_cp
        if k == n_ticks or not active.any():
            rec.add(k * T, pos, f, true_cp[5], true_cp[0])
            k_stop = k
            break
        n = min(N, n_blk - o)
        if recording:
            rec.add(k * T, pos, frec[:, o // N] if is_human else f,
                    true_cp[5], true_cp[0])
        pos = pos_next if paired else advance(pos, o, n,
                                               None if all_active else active)
        if is_human:
            f = flast[:, o // N]
        o += n
        if o == n_blk:  # the block is applied: keep its last d commands
            if d:
                V[:, :d] = V[:, n_blk:n_blk + d]
            o = 0
        if bar is not None:
            bar.update(n)
        k += n
    return _path_result(rec, diverged, div_time, end_time, done, k_stop, T)


