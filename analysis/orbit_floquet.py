r"""Floquet stability of the simulator's own periodic orbit (path task).

:mod:`analysis.floquet` linearises a model of the path loop; this module
linearises the simulator itself.  The frame map ``X[j+1] = G(X[j])`` below
is the tick loop of :func:`models.simulate.simulate` for the path task
(``_run_path``: camera reading and closest point at the frame's first tick,
the fixture inputs of the frame ``L`` frames old, the law of eqs. (8), (11)
per tick, the command applied ``d`` ticks late, ``p += T v``) written on a
state vector, for the perfect user and for the operator who sees the
display (push along the displayed tangent, correction ``-K_h e`` along its
normal with ``e`` the error displayed ``d_h`` ticks earlier), without
tremor, push variation or noise (those make the loop aperiodic).  The test
suite checks ``G`` against :func:`models.simulate.simulate` runs (positions
to rounding).

State ``X`` at the start of frame ``j`` (before its camera reading): tool
position ``p`` (2), the camera's closest-point data ``(t_x, t_y, e)`` of
frames ``j - 1 ... j - Q`` (``Q``: the deepest lag the law or the operator
uses) and the last ``d`` tick commands (2 each).

The periodic orbit
------------------
The sine ``y = A sin(2 pi x / lambda)`` is invariant under ``S: (x, y) ->
(x + lambda/2, -y)`` (tangents ``(t_x, -t_y)``, errors ``-e``, velocities
``(v_x, -v_y)``), and the steady motion along it is the orbit ``G^M(X_0) =
S(X_0)`` of ``M`` frames a half wavelength.  The tool's mean arc speed is
set by the dynamics and is not a whole number of frames a half wavelength,
so the curve is scaled (a similar curve, ``r A`` and ``r lambda``) by the
unknown ``r`` that makes it so (``M`` the nearest whole number:
``|r - 1| <= 1 / (2 M)``); the result reports ``r``,
:func:`sine_orbit_boundary` (``check_frames``) measures the effect by the
boundary at ``M +/- 1``, and :func:`sine_orbit_boundary_unscaled`
interpolates the boundary to ``r = 1`` (9e-6 at the paper's design, +0.16 %
at c_tau 0.3, 4 N, two frames of latency).  On a circle (radius ``R``, centre 0, counter-clockwise) the orbit is a
relative equilibrium: ``G(X_0) = Rot_psi(X_0)``, one frame, the turn ``psi``
per frame unknown.

Unknowns ``(X_0 without p_x, r or psi)``, equations ``G^M(X_0) - S(X_0) =
0``, phase condition ``p_x`` fixed (sine; ``p_y = 0`` on the circle):
Newton, with the Jacobian by complex-step differentiation (``Im G(X + i h
e_k) / h``, ``h = 1e-30``: exact to rounding, no difference error) of the
same map, every direction at once (a batch).  Converged when every
residual is below ``1e-12`` of its scale (or below ``1e-7`` and no longer
decreasing: the rounding floor of the ``M``-frame product, about 1e-9 where
``rho`` is 1e3).

Monodromy and the neutral multiplier
------------------------------------
``Phi = S^{-1} D G^M(X_0)`` (complex-step, the same pass).  The orbit's
tangent ``v = dX_0 / dp_x`` (implicit differentiation of the solution along
the family of phase conditions) is the shift along the path: ``Phi v = v``
(a multiplier exactly 1 when the family is exact; the result reports
``|Phi v - v| / |v|`` and ``dr/dp_x``).  It is deflated explicitly: on the
quotient by ``span(v)``, in the coordinates other than ``p_x``,
``Phi_q = Phi[o, o] - v[o] Phi[p_x, o]``, whose eigenvalues are those of
``Phi`` without the one of ``v``.  Stability: ``rho_q = max |eig Phi_q| < 1``
(the redundant closest-point data add zero multipliers).

The boundary
------------
``ln rho_q`` against ``ln g`` (``g = k_d / (1 - k_d)``): from a start
(default the straight path's exact boundary) the orbit is continued upwards
while it is stable (secant steps), and the stable window ends either at a
bracketed sign change, refined by :func:`scipy.optimize.brentq` to ``xtol``
in ``ln g`` (``kind = "crossing"``, read from the critical multiplier's
argument: Neimark-Sacker for a complex pair, a symmetry-breaking pitchfork
at -1, a fold or a new S-periodic branch at +1), or where Newton's continuation finds no orbit any more,
the gap halved to ``lost_tol`` (``kind = "orbit lost"``: the last orbit
found is the reading; that no orbit exists past it is not proved).  The
continuation follows one branch: a solution that leaves the secant
predictor by more than half the step's change is refused and the step
halved (near the operator's pitchfork at c_tau 0.6, 0.25 s, no latency, a
second, stable orbit with a frame-alternating oscillation is born, and
Newton from a distant guess lands on it).  Measured on the sine's hardest
cases: the operator at c_tau 0.6, 0.25 s, no latency crosses at +1
(0.511919, 100 N/m, 2 N); the perfect user at c_tau 0.6, 4 N, 1-2 frames of
latency keeps a stable orbit 4-22 % above the straight path's boundary (the
orbit carries a 10-frame oscillation on the straight stretches) until it is
lost (0.180341 at one frame and one tick, with rho 0.73 and the phase
multiplier 0.9986 there).  What is proved: in the model's arithmetic, ``ln rho_q`` is
continuous in ``g`` (the orbit and the deflated monodromy vary smoothly
while Newton converges), so a crossing lies in the returned bracket
(intermediate values; both end values are reported).  Not proved: that it
is the only crossing, or stability between the search start and the
bracket; floating-point error is not bounded rigorously (the residuals are
reported).  The search itself is in :mod:`analysis.orbit_search` (its names
are importable from here).

The unscaled curve (r = 1)
--------------------------
Where the offset is large the count ``M`` moves with the scale itself, and
no count has ``|r - 1| <= 1/(2M)``: c_tau 0.6, 4 N, two frames of latency,
one tick, k_d 0.1403: ``M = 164`` at ``r = 0.99293``, ``M = 165`` at ``r =
1.00820``; the nearest-count continuation toggles between them and loses
the orbit (0.140406).  On the sine, where that continuation loses the orbit,
:mod:`analysis.orbit_search` continues again from its last stable point
with the orbits of the two counts whose scales bracket 1 (each at its fixed
count), ``ln rho`` interpolated linearly in ``r`` to ``r = 1``
(``UnscaledFloquet``; one count between them may have lost its orbit).
That case then crosses at -1 at 0.168558; the simulator's half period there
equals the interpolated one to 1e-5 (171.070 against 171.071 frames at
0.16687).  Not proved: that ``ln rho`` is linear in ``r`` between the counts
(it is not, near a resonance of the straight stretches' oscillation with
the count: c_tau 0.3, 4 N, two frames, k_d 0.07096: ``ln rho`` +0.13 at 153
frames, -0.52 at 154).

Assumptions (stated in every result): the simulator's model of the camera
(no noise, no quantisation), the perfect user or the display operator with
constant push, no tremor, no arm, no controller dynamics; the sine scaled by
``r`` (above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["OrbitFloquet", "OrbitBoundary", "orbit_floquet", "orbit_boundary",
           "sine_orbit_boundary", "circle_orbit_boundary", "SineGeometry",
           "CircleGeometry", "frame_map_run", "sine_orbit_check",
           "sine_orbit_boundary_unscaled", "ORBIT_METHOD",
           "ORBIT_ASSUMPTIONS"]

ORBIT_METHOD = ("Floquet of the simulator's own frame map: periodic orbit by Newton "
                "(phase condition, complex-step Jacobian), monodromy by complex step, "
                "the orbit tangent's multiplier deflated, brentq on ln rho in ln g "
                "inside a bracketing sign change")
ORBIT_ASSUMPTIONS = ("simulator path tick loop (camera without noise, perfect user or "
                     "the display operator with constant push, no tremor, no arm, no "
                     "controller dynamics); the sine scaled by r to a whole number of "
                     "frames a half wavelength")

_H = 1e-30          # complex step
_NEWTON_ITERS = 6   # closest-point Newton steps from the tool's own x


# --------------------------------------------------------------------------
# geometries (complex-safe: analytic functions only)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class SineGeometry:
    """``y = r A sin(2 pi x / (r lambda))``; the symmetry parameter is ``r``."""

    amplitude: float = 0.035
    wavelength: float = 0.070

    def constants(self, q, dtype=None):
        """``(A, k, A k, A k k, 1)`` of the curve scaled by ``q`` (arrays for
        an array ``q``): :meth:`closest`'s, formed once for a run of frames
        at one ``q`` (:class:`_FrameMap`).  With ``dtype`` (the iterates'
        dtype) the numbers (a Python ``q``'s four and the 1) are 0-d arrays
        of it: the values a ufunc casts them to, so the same operations
        without the cast (about 0.7 us less a call on the map's small
        complex arrays)."""
        A = self.amplitude * q
        k = 2.0 * math.pi / (self.wavelength * q)
        Ak = A * k
        out = (A, k, Ak, Ak * k, 1.0)
        if dtype is None:
            return out
        return tuple(v if isinstance(v, np.ndarray) else np.array(v, dtype) for v in out)

    def closest(self, px, py, q, consts=None):
        # Newton on phi = (x - px) + A k cos(kx) (A sin(kx) - py) from px;
        # the products A k and A k k (arrays for a complex q) and each k x
        # formed once: the operations of ``akc = A * k * c`` and ``1 + akc^2
        # - A * k * k * s * dy`` in their order, so the same numbers
        # (``consts``: :meth:`constants` of this q, when the caller has them).
        # After the first step the iterates' arrays are reused (out=): the
        # same operations on the same operands
        A, k, Ak, Akk, one = self.constants(q) if consts is None else consts
        x = px
        for it in range(_NEWTON_ITERS):
            if it == 0:
                kx = k * x
                s, c = np.sin(kx), np.cos(kx)
                dy = A * s
                dy -= py                       # A s - py
                akc = Ak * c
                phi = x - px
                t = akc * dy
                phi += t                       # (x - px) + akc dy
                dphi = akc * akc
                t = Akk * s
            else:
                np.multiply(k, x, kx)
                np.sin(kx, s)
                np.cos(kx, c)
                np.multiply(A, s, dy)
                dy -= py
                np.multiply(Ak, c, akc)
                np.subtract(x, px, phi)
                np.multiply(akc, dy, t)
                phi += t
                np.multiply(akc, akc, dphi)
                np.multiply(Akk, s, t)
            np.add(one, dphi, dphi)            # 1 + akc^2
            t *= dy
            dphi -= t                          # 1 + akc^2 - Akk s dy
            phi /= dphi
            x = x - phi if it == 0 else np.subtract(x, phi, x)
        kx = k * x
        s, c = np.sin(kx), np.cos(kx)
        akc = Ak * c
        nrm = akc * akc
        nrm = np.sqrt(np.add(one, nrm, nrm))
        tx, ty = one / nrm, akc / nrm
        # e = (p - closest) . left normal (-t_y, t_x)
        e = -(px - x) * ty + (py - A * s) * tx
        return tx, ty, e

    def symmetry(self, X, q, lay, inverse=False):
        """``S`` (or ``S^-1``) on state rows ``X`` (n, B)."""
        Y = X.copy()
        sh = 0.5 * self.wavelength * q
        Y[lay.px] = X[lay.px] - sh if inverse else X[lay.px] + sh
        Y[lay.mirror] = -X[lay.mirror]
        return Y

    def start(self, x):
        """Point and tangent of the curve at ``x`` (scale 1)."""
        A, k = self.amplitude, 2.0 * math.pi / self.wavelength
        akc = A * k * math.cos(k * x)
        n = math.sqrt(1 + akc * akc)
        return (x, A * math.sin(k * x)), (1 / n, akc / n)

    def half_arc(self):
        from models.tasks import SinePath

        g = SinePath(amplitude=self.amplitude, wavelength=self.wavelength)
        return float(g.arc_length(0.0, self.wavelength / 2))


@dataclass(frozen=True)
class CircleGeometry:
    """Circle of radius ``R`` about the origin, counter-clockwise, ``e > 0``
    inside; the symmetry parameter is the turn ``psi`` a period (rad)."""

    radius: float = 0.02

    def closest(self, px, py, q):
        rr = np.sqrt(px * px + py * py)
        nx, ny = px / rr, py / rr
        return -ny, nx, self.radius - rr

    def symmetry(self, X, q, lay, inverse=False):
        a = -q if inverse else q
        c, s = np.cos(a), np.sin(a)
        Y = X.copy()
        for ix, iy in lay.vectors:
            Y[ix] = c * X[ix] - s * X[iy]
            Y[iy] = s * X[ix] + c * X[iy]
        return Y

    def start(self, angle):
        R = self.radius
        return (R * math.cos(angle), R * math.sin(angle)), (-math.sin(angle), math.cos(angle))


# --------------------------------------------------------------------------
# the simulator's frame map
# --------------------------------------------------------------------------
class _Layout:
    def __init__(self, Q, d):
        self.Q, self.d = Q, d
        self.n = 2 + 3 * Q + 2 * d
        self.px, self.py = 0, 1
        ring = [(2 + 3 * i, 3 + 3 * i, 4 + 3 * i) for i in range(Q)]
        vel = [(2 + 3 * Q + 2 * i, 3 + 3 * Q + 2 * i) for i in range(d)]
        self.ring, self.vel = ring, vel
        self.mirror = np.array([1] + [r[1] for r in ring] + [r[2] for r in ring]
                               + [v[1] for v in vel], dtype=int)
        self.vectors = [(0, 1)] + [(r[0], r[1]) for r in ring] + list(vel)
        self.scales = None


def _timing(user, design):
    from models.params import paper_design

    p = paper_design("path", user)
    for k, v in design.items():
        if k not in p:
            raise TypeError(f"unknown keyword {k!r}")
        p[k] = float(v)
    T = p["servo_period"]

    def ticks(x, name, unit=T):
        n = x / unit
        r = round(n)
        if r < 0 or abs(n - r) > 1e-9 * max(1.0, n):
            raise ValueError(f"{name}={x!r} is not a whole number >= 0 of {unit:g} s")
        return int(r)

    N = ticks(p["sensor_period"], "sensor_period")
    if N < 1:
        raise ValueError(f"sensor_period={p['sensor_period']!r} is below servo_period")
    d = ticks(p["servo_delay"], "servo_delay")
    L = ticks(p["sensor_latency"], "sensor_latency", p["sensor_period"])
    dh = ticks(p["human_delay"], "human_delay") if user == "human" else 0
    return p, T, N, d, L, dh


class _FrameMap:
    """``G`` on state columns (n, B), complex-safe."""

    def __init__(self, geom, user, design):
        if user not in ("perfect", "human"):
            raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")
        p, T, N, d, L, dh = _timing(user, design)
        self.geom, self.user, self.p = geom, user, p
        self.T, self.N, self.d, self.L, self.dh = T, N, d, L, dh
        self.human = user == "human"
        # deepest frame lag used: the law's L, the operator's displayed frame
        # (k - d_h) // N - L for the ticks k of the frame
        Q = L
        if self.human:
            Q = max(Q, L + (dh + N - 1) // N)
        self.lay = _Layout(Q, d)
        self.c, self.ct, self.F = p["c"], p["c_tau"], p["force"]
        self.Kh = p["human_gain"] if self.human else 0.0
        self.s = p["error_scale"]
        # the operator's ticks i of a frame by the lag -((i - d_h) // N) + L
        # of the frame whose error they display: runs (i0, i1, lag)
        self._lag_runs = []
        for i in range(N):
            lag = -((i - dh) // N) + L
            if self._lag_runs and self._lag_runs[-1][2] == lag:
                self._lag_runs[-1][1] = i + 1
            else:
                self._lag_runs.append([i, i + 1, lag])
        self._sine = isinstance(geom, SineGeometry)
        self._q = self._qdt = self._qc = None  # the last q, X's dtype, the constants
        self._cst = {}  # dtype -> s, F, c, c_tau, T, K_h as 0-d arrays
        self._kdc = None  # the last float k_d, its dtype, 1 - k_d and k_d as 0-d arrays

    def step(self, X, q, kd):
        """One frame from state columns ``X`` (n, B); ``kd`` scalar or (B,).

        The commands of the delay line and the frame's ticks are summed in a
        ``(d + N, 2, B)`` block (``np.add.reduce`` over its first axis with
        initial 0: ``sum()`` of the rows in their order, so the same
        numbers); the sine's constants of ``q`` are formed once for the
        calls with the same ``q`` object (a run's frames; ``q`` is never
        changed in place)."""
        lay, N, d, Q = self.lay, self.N, self.d, self.lay.Q
        px, py = X[0], X[1]
        if self._sine:
            if q is not self._q or X.dtype != self._qdt:
                self._q, self._qdt = q, X.dtype
                self._qc = self.geom.constants(q, np.result_type(X.dtype, q))
            tx, ty, e = self.geom.closest(px, py, q, self._qc)
        else:
            tx, ty, e = self.geom.closest(px, py, q)
        # the numbers as 0-d arrays of the iterates' dtype (SineGeometry.constants)
        dt = tx.dtype
        cs = self._cst.get(dt)
        if cs is None:
            cs = self._cst[dt] = tuple(np.array(v, dt) for v in (
                self.s, self.F, self.c, self.ct, self.T, self.Kh))
        s_, F_, c, ct, T, Kh = cs
        if self.L:
            ia, ib, ic = lay.ring[self.L - 1]
            Dx, Dy, ef = X[ia], X[ib], X[ic]
        else:
            Dx, Dy, ef = tx, ty, e
        dn = np.sqrt(Dx * Dx + Dy * Dy)
        dux, duy = Dx / dn, Dy / dn
        se = s_ * ef
        ux, uy = se * Dy, -se * Dx
        du_u = dux * ux + duy * uy
        uKx, uKy = ux - dux * du_u, uy - duy * du_u
        kc = self._kdc
        if kc is not None and kd is kc[0] and kc[1] == dt:
            k1, kd = kc[2], kc[3]      # a run's frames pass the same float
        else:
            kd0 = kd
            k1 = np.asarray(1.0 - kd, dt)
            kd = np.asarray(kd, dt)
            # only a float (immutable; kept alive here, so `is` means its value)
            self._kdc = (kd0, dt, k1, kd) if type(kd0) is float else None

        def vel(fx, fy):
            fn = np.sqrt(fx * fx + fy * fy)
            dfd = dux * fx + duy * fy
            kfn = kd * fn
            gx = k1 * (dux * dfd) + kfn * uKx
            gy = k1 * (duy * dfd) + kfn * uKy
            gn = np.sqrt(gx * gx + gy * gy)
            gux, guy = gx / gn, gy / gn
            gf = gux * fx + guy * fy
            ax, ay = gux * gf, guy * gf      # [D_g] f
            return c * (ct * (fx - ax) + ax), c * (ct * (fy - ay) + ay)

        # the commands: the delay line's d (oldest first), then the frame's
        # N ticks (runs of ticks with one command)
        if not self.human:
            runs = [(0, N, vel(F_ * Dx, F_ * Dy))]
        else:
            # tick i of the frame: the error displayed d_h ticks earlier is
            # that of frame (i - d_h) // N - L relative to this one
            FDx, FDy = F_ * Dx, F_ * Dy
            runs = []
            for i0, i1, lag in self._lag_runs:
                eh = X[lay.ring[lag - 1][2]] if lag else e
                keh = Kh * eh
                fx = FDx + keh * Dy
                fy = FDy - keh * Dx
                runs.append((i0, i1, vel(fx, fy)))
        v0 = runs[0][2][0]
        # np.broadcast_shapes and np.result_type for the usual same shapes and
        # dtypes are X's (the functions cost several us a frame)
        Bc = X.shape[1:]
        if np.shape(v0) != Bc:
            Bc = np.broadcast_shapes(Bc, np.shape(v0))
        qdt = X.dtype if getattr(v0, "dtype", None) == X.dtype else np.result_type(X, v0)
        queue = np.empty((d + N, 2) + Bc, dtype=qdt)
        if d:
            queue[:d] = X[2 + 3 * Q:].reshape((d, 2) + X.shape[1:])
        for i0, i1, (vx, vy) in runs:
            queue[d + i0:d + i1, 0] = vx
            queue[d + i0:d + i1, 1] = vy
        # sum() of the N applied commands (0 + v_0 + v_1 + ...), both axes
        sxy = np.add.reduce(queue[:N], axis=0, initial=0)
        Y = np.empty_like(X)
        np.multiply(T, sxy, sxy)
        if sxy.dtype == Y.dtype:
            np.add(X[:2], sxy, out=Y[:2])      # p + T sum(v)
        else:
            Y[:2] = X[:2] + sxy
        if Q:
            Y[2], Y[3], Y[4] = tx, ty, e
            Y[5:2 + 3 * Q] = X[2:3 * Q - 1]    # the ring shifted by one frame
        if d:
            Y[2 + 3 * Q:] = queue[N:].reshape((2 * d,) + Bc)
        return Y

    def initial(self, where):
        """A state on the curve at ``where`` (zero error, the push's velocity)."""
        (x0, y0), (tx, ty) = self.geom.start(where)
        X = np.zeros(self.lay.n)
        X[0], X[1] = x0, y0
        for a, b, c in self.lay.ring:
            X[a], X[b] = tx, ty
        for a, b in self.lay.vel:
            X[a], X[b] = self.c * self.F * tx, self.c * self.F * ty
        return X

    def scales(self):
        sc = np.ones(self.lay.n)
        L0 = getattr(self.geom, "wavelength", None) or self.geom.radius
        sc[0] = sc[1] = L0
        for a, b, c in self.lay.ring:
            sc[c] = L0
        for a, b in self.lay.vel:
            sc[a] = sc[b] = self.c * self.F
        return sc


def frame_map_run(geom, user, k_d, frames, *, start=0.0, initial_error=0.0, **design):
    """Positions of the frame map from the simulator's start (for tests).

    Starts like :func:`models.simulate.simulate` on the curve at ``start``
    with ``initial_error`` along the left normal, zero commands in the delay
    line, and the frames before the first one taken as the start's tangent
    with zero error; returns ``(frames + 1, 2)`` positions at frame starts.
    """
    m = _FrameMap(geom, user, design)
    (x0, y0), (tx, ty) = geom.start(start)
    X = np.zeros((m.lay.n, 1))
    X[0], X[1] = x0 - ty * initial_error, y0 + tx * initial_error
    for a, b, c in m.lay.ring:
        X[a], X[b] = tx, ty
    out = [X[:2, 0].copy()]
    q = 1.0 if isinstance(geom, SineGeometry) else 0.0
    for _ in range(int(frames)):
        X = m.step(X, q, float(k_d))
        out.append(X[:2, 0].real.copy())
    return np.array(out)


# --------------------------------------------------------------------------
# periodic orbit, monodromy, deflation
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class OrbitFloquet:
    """Floquet data of the periodic orbit at one gain.

    Attributes
    ----------
    k_d : float
    rho : float
        Largest multiplier modulus with the orbit tangent's deflated.
    log_rho : float
        ``ln rho`` (per period).
    exponent : float
        ``ln rho / (M N T)`` (1/s).
    neutral : float
        The tangent's multiplier ``(Phi v)_{p_x} / v_{p_x}``.
    neutral_residual : float
        ``|Phi v - neutral v| / |v|`` (scaled state norm).
    multipliers : ndarray
        Eigenvalues of the deflated monodromy, by decreasing modulus.
    full_multipliers : ndarray
        Eigenvalues of ``Phi`` itself.
    q : float
        The scale ``r`` (sine) or the turn ``psi`` a frame (circle, rad).
    dq_dphase : float
        ``dr/dp_x`` (1/m) or ``dpsi/dp_x``: 0 for an exact family.
    frames : int
        Frames a period ``M``.
    newton_iterations : int
    residual : float
        Largest scaled residual of the orbit equations.
    state : ndarray
        ``X_0``.
    offset : ndarray
        The camera's error ``e`` along the orbit's frames (m).
    """

    k_d: float
    rho: float
    log_rho: float
    exponent: float
    neutral: float
    neutral_residual: float
    multipliers: np.ndarray
    full_multipliers: np.ndarray
    q: float
    dq_dphase: float
    frames: int
    newton_iterations: int
    residual: float
    state: np.ndarray = field(repr=False)
    offset: np.ndarray = field(repr=False)


class _Orbit:
    def __init__(self, geom, user, design, frames=None):
        self.m = _FrameMap(geom, user, design)
        m = self.m
        V = m.c * m.F
        if isinstance(geom, SineGeometry):
            P = geom.half_arc() / (V * m.N * m.T)
            self.M = max(1, int(round(P))) if frames is None else int(frames)
            self.fixed_frames = frames is not None
            # the forward run measures the count on the curve scaled by q0
            self.q0 = 1.0 if frames is None else self.M / P
            self.where = 0.25 * geom.wavelength
        else:
            self.M = 1 if frames is None else int(frames)
            self.fixed_frames = True
            self.q0 = V * m.N * m.T / geom.radius * self.M
            self.where = 0.0
        self.sc = m.scales()
        self.qscale = 1.0
        self.guess = None
        self.branch = []
        # Newton's outcomes by their exact inputs (:meth:`_newton`)
        self._tried = {}

    def _propagate(self, X0, q, kd, dirs, qdir):
        """``G^M`` from ``X0 + i h dirs`` (n, B) with ``q + i h qdir``."""
        X = X0[:, None] + 1j * _H * dirs
        qq = q + 1j * _H * qdir
        offs = []
        with np.errstate(all="ignore"):
            for _ in range(self.M):
                X = self.m.step(X, qq, kd)
                offs.append(X[2 + 2, 0].real if self.m.lay.Q else np.nan)
        return X, np.array(offs)

    def _jac(self, X0, q, kd):
        n = X0.size
        dirs = np.zeros((n, n + 1))
        dirs[:, :n] = np.eye(n)
        qdir = np.zeros(n + 1)
        qdir[n] = 1.0
        X, offs = self._propagate(X0, q, kd, dirs, qdir)
        G = X[:, 0].real
        J = X.imag / _H                       # (n, n+1): d G^M / d(X0, q)
        return G, J[:, :n], J[:, n], offs

    def _S(self, X, q, inverse=False):
        return self.m.geom.symmetry(X[:, None], q, self.m.lay, inverse)[:, 0]

    def _S_lin(self, q):
        n = self.m.lay.n
        E = np.eye(n)
        return self.m.geom.symmetry(E, q, self.m.lay, False) - (
            self.m.geom.symmetry(np.zeros((n, n)), q, self.m.lay, False))

    def _dS_dq(self, X, q):
        h = 1e-7
        return (self._S(X, q + h) - self._S(X, q - h)) / (2 * h)

    def _warm(self, kd, q, rounds=3):
        """Forward frames from the curve at a damped gain; the symmetry
        parameter re-estimated from the measured advance (the mean speed
        along the curve is not exactly ``c F``); ``rounds`` half
        wavelengths."""
        X = self.m.initial(self.where)[:, None].astype(float)
        geom = self.m.geom
        if not isinstance(geom, SineGeometry):
            for rnd in range(3):
                turn = 0.0
                for _ in range(200):
                    a = X[:2, 0].copy()
                    X = self.m.step(X, q, kd)
                    b = X[:2, 0]
                    turn += math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
                q = self.M * turn / 200
            return X[:, 0].real, q
        # frames for the tool's x to advance half a wavelength, interpolated;
        # scaling the curve by r scales that count by r
        P = None
        for rnd in range(rounds):
            x0 = X[0, 0]
            goal = x0 + 0.5 * geom.wavelength * q
            P = None
            prev = x0
            for j in range(1, 4 * self.M + 1):
                X = self.m.step(X, q, kd)
                x = X[0, 0]
                if x >= goal:
                    P = j - 1 + (goal - prev) / (x - prev)
                    break
                prev = x
            if P is None or not np.all(np.isfinite(X)):
                raise ArithmeticError("the forward run does not follow the curve")
        # back by whole wavelengths, then the similar state on the curve
        # scaled to the measured count (positions and errors scale with it)
        X = X.copy()
        X[0] -= math.floor(X[0, 0] / (geom.wavelength * q)) * geom.wavelength * q
        if not self.fixed_frames:      # the nearest whole count at this speed
            self.M = max(1, int(round(P / q)))
        qn = q * self.M / P
        X[:2] *= qn / q
        for a, b, c in self.m.lay.ring:
            X[c] *= qn / q
        return X[:, 0].real, qn

    def _newton(self, kd, X0, q, max_iter=30):
        """Newton on the orbit equations from ``(X0, q)`` at ``kd``:
        ``(X0, q, iterations, (G, DX, Dq, offsets))`` at the solution.

        A pure function of its arguments and the frame count ``M`` (the map,
        the scales and the phase condition are fixed per instance), so its
        outcome is kept by the exact bits of the inputs and a repeated call
        returns (copies of) the same numbers or raises the same error
        without the propagations.  The continuation repeats calls: its
        halving (:meth:`_continue`) retries the same failing Newton when the
        guess was made at the same ``k_d`` (the count switch of
        :meth:`solve`, a new count of :class:`analysis.orbit_search.
        _UnscaledOrbit`), since the midpoint of a ``k_d`` and itself is the
        same ``k_d`` to within its logit's rounding."""
        key = (self.M, float(kd).hex(), float(q).hex(), X0.dtype.str, X0.shape,
               X0.tobytes(), max_iter)
        out = self._tried.get(key)
        if out is None:
            try:
                out = self._newton_run(kd, X0, q, max_iter)
            except (ArithmeticError, np.linalg.LinAlgError) as exc:
                out = (type(exc), exc.args)
            self._tried[key] = out
        if len(out) == 2:
            raise out[0](*out[1])
        X0, q, it, jac = out
        return X0.copy(), q, it, tuple(a.copy() for a in jac)

    def _newton_run(self, kd, X0, q, max_iter):
        n = self.m.lay.n
        free = np.array([i for i in range(n) if i != self._fixed()])
        X0 = X0.copy()
        res = math.inf
        for it in range(1, max_iter + 1):
            G, DX, Dq, offs = self._jac(X0, q, kd)
            R = G - self._S(X0, q)
            prev, res = res, float(np.max(np.abs(R) / self.sc))
            # converged, or at the rounding floor of the M-frame product
            if res < 1e-12 or (res < 1e-7 and res > 0.2 * prev):
                return X0, q, it, (G, DX, Dq, offs)
            if it > 4 and res > 0.5 * prev:     # not converging: give up early
                break
            Sl = self._S_lin(q)
            A = np.empty((n, n))
            A[:, :-1] = (DX - Sl)[:, free]
            A[:, -1] = Dq - self._dS_dq(X0, q)
            if not np.all(np.isfinite(A)) or not math.isfinite(res) or res > 1e3:
                break
            step = np.linalg.solve(A, -R)
            X0[free] += step[:-1]
            q += step[-1]
        raise ArithmeticError(f"no periodic orbit found: residual {res:.3g} after "
                              f"{it} Newton iterations at k_d = {kd:.6g}")

    def _on_branch(self, lg, X0, q):
        """Is the orbit at ``ln g = lg`` the continuation of the last two?
        (secant predictor: a smooth branch deviates from it by O(h^2), a jump
        to another orbit near a bifurcation by O(sqrt h); accepted within half
        the predicted change, or half the last step's change for a shorter
        step)."""
        hist = [h for h in self.branch if h[3] == self.M]
        if len(hist) < 2:
            return True
        (la, Xa, qa, _), (lb, Xb, qb, _) = hist[-2:]
        if lb == la or lg == lb:
            return True
        w = (lg - lb) / (lb - la)
        pred = Xb + (Xb - Xa) * w
        dev = max(float(np.max(np.abs(X0 - pred) / self.sc)), abs(q - (qb + (qb - qa) * w)))
        # half the change the predictor expects, at least half the last step's
        # (a short step after a long one is not held to the long one's curvature)
        chg = max(float(np.max(np.abs(Xb - Xa) / self.sc)), abs(qb - qa)) * max(abs(w), 1.0)
        return dev <= 0.5 * chg + 1e-9

    def _continue(self, kd, depth=0):
        """Newton at ``kd`` from the last orbit, halving the step in ``ln g``
        (continuation) when it fails or lands off the branch (a secant
        predictor check, :meth:`_on_branch`)."""
        X0, q, kprev = self.guess
        lg = math.log(kd / (1 - kd))
        try:
            X0, q, it, jac = self._newton(kd, X0, q)
            if depth < 6 and not self._on_branch(lg, X0, q):
                raise ArithmeticError("the orbit found is off the continued branch")
        except (ArithmeticError, np.linalg.LinAlgError):
            if depth >= 6:
                raise
            lm = 0.5 * (lg + math.log(kprev / (1 - kprev)))
            self._continue(math.exp(lm) / (1 + math.exp(lm)), depth + 1)
            return self._continue(kd, depth + 1)
        self.guess = (X0, q, kd)
        self.branch = (self.branch + [(lg, X0.copy(), q, self.M)])[-2:]
        return X0, q, it, jac

    def solve(self, kd):
        m, n = self.m, self.m.lay.n
        if self.guess is None:
            # start where the loop is damped (forward runs settle there) but
            # the gain holds the curve: the first of these that converges
            err = None
            for fac in (0.8, 0.9, 0.6, 0.97):
                gw = fac * kd / (1 - kd)
                kw = gw / (1 + gw)
                try:
                    with np.errstate(all="ignore"):
                        Xw, qw = self._warm(kw, self.q0)
                    X0, q = self._newton(kw, Xw, qw)[:2]
                except (ArithmeticError, np.linalg.LinAlgError) as exc:
                    err = exc
                    continue
                self.guess = (X0, q, kw)
                self.branch = [(math.log(gw), X0.copy(), q, self.M)]
                # a second point 1 % up in g seeds the branch check
                k2 = 1.01 * gw / (1 + 1.01 * gw)
                try:
                    self._continue(k2)
                except (ArithmeticError, np.linalg.LinAlgError):
                    self.guess = (X0, q, kw)
                break
            else:
                raise ArithmeticError(f"no periodic orbit found below k_d = {kd:.6g} "
                                      f"(the law may not hold the curve): {err}")
        # (no fresh forward start here when the continuation fails: the
        # simulator's frames can settle on another orbit, e.g. the frame-
        # alternating one past a period doubling of the operator at c_tau
        # 0.6, no latency, 0.25 s; the branch is followed, not switched)
        X0, q, it, (G, DX, Dq, offs) = self._continue(kd)
        # the mean speed along the curve changes with the gain (a large offset
        # cuts the crests): keep M the nearest whole count, |r - 1| <= 1/(2M)
        for _ in range(4):
            if self.fixed_frames or abs(q - 1.0) <= 0.5 / self.M + 1e-9:
                break
            Mn = max(1, int(round(self.M / q)))
            if Mn == self.M:
                break
            qn = q * Mn / self.M
            Xs = X0.copy()
            Xs[:2] *= qn / q
            for a, b, c in self.m.lay.ring:
                Xs[c] *= qn / q
            self.M = Mn
            self.guess = (Xs, qn, kd)
            X0, q, it, (G, DX, Dq, offs) = self._continue(kd)
        free = np.array([i for i in range(n) if i != self._fixed()])
        R = G - self._S(X0, q)
        res = float(np.max(np.abs(R) / self.sc))
        Sl = self._S_lin(q)
        A = np.empty((n, n))
        A[:, :-1] = (DX - Sl)[:, free]
        A[:, -1] = Dq - self._dS_dq(X0, q)
        # monodromy S^-1 DG^M and the orbit tangent dX0/dphase
        Phi = np.linalg.solve(Sl, DX)
        fx = self._fixed()
        dz = np.linalg.solve(A, -(DX - Sl)[:, fx])
        v = np.zeros(n)
        v[fx] = 1.0
        v[free] = dz[:-1]
        dq = float(dz[-1])
        Pv = Phi @ v
        mu = Pv[fx] / v[fx]
        vs = v / self.sc
        nres = float(np.linalg.norm((Pv - mu * v) / self.sc) / np.linalg.norm(vs))
        # quotient by span(v): the coordinates other than the fixed one
        o = free
        Phq = Phi[np.ix_(o, o)] - np.outer(v[o], Phi[fx, o])
        ev = np.linalg.eigvals(Phq)
        ev = ev[np.argsort(-np.abs(ev))]
        rho = float(np.abs(ev[0]))
        full = np.linalg.eigvals(Phi)
        full = full[np.argsort(-np.abs(full))]
        per = self.M * m.N * m.T
        lr = math.log(rho) if rho > 0 else -math.inf
        return OrbitFloquet(k_d=float(kd), rho=rho, log_rho=lr, exponent=lr / per,
                            neutral=float(mu), neutral_residual=nres, multipliers=ev,
                            full_multipliers=full, q=float(q), dq_dphase=dq,
                            frames=self.M, newton_iterations=it, residual=res,
                            state=X0.copy(), offset=offs)

    def _fixed(self):
        # the phase condition: p_x on the sine, p_y on the circle (start at
        # angle 0 on the positive x axis)
        return 0 if isinstance(self.m.geom, SineGeometry) else 1


def orbit_floquet(geom, k_d, user="perfect", *, frames=None, **design):
    """Floquet data of the simulator's periodic orbit at one gain.

    Parameters
    ----------
    geom : SineGeometry or CircleGeometry
    k_d : float
        In ``(0, 1)``.
    user : {"perfect", "human"}
        The perfect user or the operator who sees the display (constant
        push, no tremor).
    frames : int, optional
        Frames a period (sine: default the nearest whole number to a half
        wavelength at the speed ``c F``; circle: 1).
    **design
        Path keywords of :func:`models.params.paper_design`.

    Returns
    -------
    OrbitFloquet
    """
    if not (0.0 < float(k_d) < 1.0):
        raise ValueError(f"k_d={k_d!r} is outside (0, 1)")
    return _Orbit(geom, user, {k: v for k, v in design.items() if k != "k_d"},
                  frames).solve(float(k_d))


# the boundary search (continuation, readings) lives in analysis.orbit_search;
# its names stay importable from here (loaded on first use: orbit_search
# imports this module)
_SEARCH_NAMES = ("OrbitBoundary", "orbit_boundary", "sine_orbit_boundary",
                 "circle_orbit_boundary", "sine_orbit_check",
                 "sine_orbit_boundary_unscaled", "_multiplier_kind")


def __getattr__(name):
    if name in _SEARCH_NAMES:
        from analysis import orbit_search

        return getattr(orbit_search, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
