"""The straight path's generic tick loop for one member on Python floats:
:func:`models.simulate.core._run_path` for a batch of one on the
:class:`~models.tasks.LinePath` with the canonical operator (the true error
seen, no push variation, tremor or force noise), with or without the passive
arm or an arm or impedance of :mod:`models.operators` (with no servo delay,
the hand velocity solved as
:func:`models.simulate.core._solve_hand_velocity` solves it) and the force
filter and virtual mass of :mod:`models.controller`, no velocity lag or
sensor noise (:func:`line_scalar_applies`).  Every
quantity is the same IEEE double operation in the same order as the generic
loop's numpy calls on arrays of one element (``+ - * /`` and ``sqrt`` are
correctly rounded in both; the line needs no transcendental function and its
two-component dot products are summed left to right there too,
:func:`models.fixture._dot_c`), so the results are bitwise the generic
loop's (tests/test_line_loop.py compares them); ``np.maximum``'s NaN
propagation and the zero-safe divisions of :func:`models.fixture._unit_c`
are written out, ``hypot`` is numpy's ufunc on one number, and an operator's
own state update (``free``, ``commit``) is its numpy code on arrays of one
element, as in the generic loop.  A numpy call on one element costs 0.2-1 us,
a float operation about 0.03 us: the straight-line arm runs
(tests/test_robust.py) take a fraction of the generic loop's CPU.
"""

from __future__ import annotations

import collections
import math

import numpy as np

from .. import fixture as _fixture
from ..fixture import _EPS
from ..tasks import LinePath
from ..users import _HumanSignals
from .results import _Recorder

__all__ = []


def line_scalar_applies(geom, user, human, robot, sensor, B, ctl, op):
    """True when :func:`_run_line_scalar` runs the path loop (module
    docstring); the law must be the package's own (tests replace
    ``models.simulate.core._velocity_single``)."""
    from ..operators import _ArmRuntime, _ImpedanceRuntime
    from . import core

    return (type(geom) is LinePath and B == 1 and user == "human"
            and human.sees == "true" and human.push_variation == 0
            and human.tremor == 0 and human.force_noise == 0
            and (op is None or type(op) in (_ArmRuntime, _ImpedanceRuntime))
            and robot.lag_alpha == 1.0 and sensor.noise == 0
            and sensor.resolution == 0
            and core._velocity_single is _fixture._velocity_single)


def _maximum(a, b):
    """``np.maximum(a, b)`` of two floats (a NaN in either is returned)."""
    return a if (a >= b or a != a) else b


def _unit2(d0, d1):
    """:func:`models.fixture._unit_c` of a 2-vector: divided by its largest
    absolute component, then by the norm, each division 0 where its divisor
    is not positive."""
    amax = _maximum(abs(d0), abs(d1))
    if amax > 0:
        d0, d1 = d0 / amax, d1 / amax
    else:
        d0 = d1 = 0.0
    nrm = math.sqrt(d0 * d0 + d1 * d1)
    if nrm > 0:
        return d0 / nrm, d1 / nrm
    return 0.0, 0.0


def _dg_unit2(f0, f1, terms, kd):
    """The unit closed-loop direction ``D_g`` of eq. (11) of one member, as
    :func:`models.fixture._velocity_single` and
    :func:`models.controller._dg_unit` form it (zero where it vanishes)."""
    du0, du1, uK0, uK1, k1, kb = terms
    dot = du0 * f0 + du1 * f1
    fD0, fD1 = du0 * dot, du1 * dot
    fn = math.sqrt(f0 * f0 + f1 * f1)
    a = kd * fn
    g0 = k1 * fD0 + a * uK0
    g1 = k1 * fD1 + a * uK1
    zero = math.sqrt(g0 * g0 + g1 * g1) <= (2 * _EPS) * (fn * kb)
    gu0, gu1 = _unit2(g0, g1)
    if zero:  # gu * ~zero: times 0.0
        gu0, gu1 = gu0 * 0.0, gu1 * 0.0
    return gu0, gu1


def _law(f0, f1, terms, c, ct, kd):
    """:func:`models.fixture._velocity_single` with ``terms`` (eq. 8 with
    eq. 11) of one member."""
    gu0, gu1 = _dg_unit2(f0, f1, terms, kd)
    dot = gu0 * f0 + gu1 * f1
    fD0, fD1 = gu0 * dot, gu1 * dot
    return ((f0 - fD0) * ct + fD0) * c, ((f1 - fD1) * ct + fD1) * c


def _np_minimum(a, b):
    """``np.minimum(a, b)`` of a float and a one-element array's value: a
    NaN in either is returned, and of two equal values the second (the
    sign of a zero: ``np.minimum(0.0, -0.0)`` is ``-0.0``)."""
    return a if (a < b or a != a) else b


def _np_maximum(a, b):
    """``np.maximum(a, b)`` as :func:`_np_minimum` (``np.maximum(0.0, -0.0)``
    is ``-0.0``)."""
    return a if (a > b or a != a) else b


def _mass_step2(vm, v, gu0, gu1, e1, e2):
    """:func:`models.controller._mass_step` of one member, component by
    component: ``v* + e2 dv + (e1 - e2) gu (gu . dv)``, ``dv = v_old - v*``."""
    dv0, dv1 = vm[0] - v[0], vm[1] - v[1]
    sd = gu0 * dv0 + gu1 * dv1
    de = e1 - e2
    return v[0] + e2 * dv0 + de * (gu0 * sd), v[1] + e2 * dv1 + de * (gu1 * sd)


def _hand_velocity(f0, f1, z0, s, bh, applied):
    """:func:`models.simulate.core._solve_hand_velocity` for one member on
    floats, ``applied(f0, f1)`` the velocity applied for a sensed force (the
    loop's filter, law and mass, without committing them): the same Newton
    steps and bisections, the normal ``(-0.0, 1.0)`` of the line (``n . v =
    v_0 (-0.0) + v_1``, ``f - w n`` component by component)."""
    def h(y):
        w = z0 * y + s
        v0, v1 = applied(f0 - w * -0.0, f1 - w * 1.0)
        return v0 * -0.0 + v1 * 1.0

    v0, v1 = applied(f0 - s * -0.0, f1 - s * 1.0)
    h0 = v0 * -0.0 + v1 * 1.0
    lo, hi = _np_minimum(0.0, h0), _np_maximum(0.0, h0)
    den = 1.0 + z0 * bh
    y = h0 / den if den != 0 else float(np.divide(h0, den))
    tol = 1e-13 * (abs(h0) + float(np.hypot(v0, v1))) + 1e-300
    skip = not math.isfinite(h0)
    for _ in range(60):
        g = y - h(y)
        if abs(g) <= tol or skip:
            return y
        if g < 0:
            lo = y
        if g > 0:
            hi = y
        dy = 1e-7 * (abs(y) + abs(h0)) + 1e-300
        slope = 1.0 - (h(y + dy) - h(y)) / dy
        # g / 0 is infinite or NaN: not finite, so bisected (as numpy's)
        yn = y - g / slope if slope != 0 else math.nan
        if not math.isfinite(yn) or yn <= lo or yn >= hi:
            yn = 0.5 * (lo + hi)
        y = yn
    g = y - h(y)
    if not (abs(g) <= 1e3 * tol or skip):
        raise RuntimeError(f"the hand velocity of the operator's tick did not converge "
                           f"(member 0: residual {g:.3g} m/s)")
    return y


def _run_line_scalar(geom, robot, sensor, user, human, P, timing, n_ticks,
                     stride, bound, rngs, member_rng, bar, op=None, ctl=None):
    """:func:`models.simulate.core._run_path` for one member on floats (see
    the module docstring); the same dictionary.  ``op``: the runtime of a
    :mod:`models.operators` arm or impedance, or None; ``ctl``: the
    :class:`models.controller.Controller` (force filter, virtual mass), or
    None."""
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    c, ct, kd = (float(P[k][0]) for k in ("c", "c_tau", "k_d"))
    Kh = float(P["human_gain"][0])
    s_err = sensor.error_scale
    sig = _HumanSignals(human, P["force"], 2, T, rngs, member_rng)
    sig.start_push(N * T)
    arm = human.has_arm
    M, Bd, Ka = human.arm_mass, human.arm_damping, human.arm_stiffness
    TT = T * T
    # controller elements (models.controller): the filter's gain, the mass's
    # factors (the generic loop's arrays, their one element)
    filt = ctl is not None and ctl.filters
    mass = ctl is not None and ctl.has_mass
    if filt:
        beta_f = ctl.filter_gain(T)
    if mass:
        m_e1, m_e2 = (float(a[0]) for a in ctl.mass_factors(T, P["c"], P["c_tau"]))
    yf = vm = None

    def sensed_and_applied(fx0, fx1):
        # the sensed force and the velocity applied over this tick for a
        # force (fx0, fx1): the filter y_f + beta_f (f - y_f) (started at
        # f), the law, the virtual mass (started at the first command);
        # core's _applied_now, the states not committed (the tick commits
        # them, the hand-velocity solve does not)
        fs0, fs1 = fx0, fx1
        if filt and yf is not None:
            fs0, fs1 = yf[0] + beta_f * (fx0 - yf[0]), yf[1] + beta_f * (fx1 - yf[1])
        v = _law(fs0, fs1, terms, c, ct, kd)
        if mass and vm is not None:
            v = _mass_step2(vm, v, *_dg_unit2(fs0, fs1, terms, kd), m_e1, m_e2)
        return (fs0, fs1), v

    def applied(fx0, fx1):
        return sensed_and_applied(fx0, fx1)[1]
    sx0, sy0 = (float(v) for v in geom.point(geom.start))
    tx0, ty0 = (float(v) for v in geom.tangent(geom.start))
    e0 = float(P["initial_error"][0])
    x, y = sx0 - ty0 * e0, sy0 + tx0 * e0
    R = L + dh // N + 3
    ring_t = [(tx0, ty0)] * R
    ring_e = [0.0] * R
    true_ring_e = [0.0] * (dh + 1)
    vq = collections.deque([(0.0, 0.0)] * d)
    e_hist = None
    k1 = 1.0 - kd
    end = geom.end
    prev_s = geom.start
    diverged = done = False
    div_time, end_time = math.inf, math.nan
    f0 = f1 = 0.0
    terms = push = None
    rec_t, rec_x, rec_y, rec_f0, rec_f1, rec_e, rec_s = ([] for _ in range(7))
    k_stop = n_ticks
    k = 0
    while True:
        # the line's closest point: s = x, (x, 0), tangent (1, 0), e = y
        # (models.simulate.core._path_closest); camera and true point alike
        if k % N == 0:
            j = k // N
            slot = j % R
            ring_t[slot] = (1.0, 0.0)
            ring_e[slot] = y
            if not (abs(y) <= bound and x < end):
                newly_div = not (abs(y) <= bound)
                if newly_div:
                    diverged, div_time = True, k * T
                if not newly_div and x >= end:  # once a run: the generic
                    # loop's numpy calls on one element
                    ds = np.array([x - prev_s])
                    frac = np.divide(end - prev_s, ds, out=np.ones(1), where=ds > 0)
                    frac = np.clip(frac, 0.0, 1.0)
                    end_time = float(((k - N) * T + frac * N * T)[0]) if k > 0 else 0.0
                    done = True
            prev_s = x
            jf = j - L
            if jf >= 0:
                (D0, D1), ef = ring_t[jf % R], ring_e[jf % R]
            else:
                (D0, D1), ef = (tx0, ty0), 0.0
            # u = s (closest - tool) = -s e n, n = (-ty, tx); _frame_terms
            w = s_err * ef
            u0, u1 = w * D1, -w * D0
            du0, du1 = _unit2(D0, D1)
            dot = du0 * u0 + du1 * u1
            kb = k1 + kd * math.sqrt(u0 * u0 + u1 * u1)
            terms = (du0, du1, u0 - du0 * dot, u1 - du1 * dot, k1, kb)
            push = float(sig.next_push()[0])
        e, s_now = y, x
        recording = k % stride == 0
        if k == n_ticks or diverged or done:
            rec_t.append(k * T), rec_x.append(x), rec_y.append(y)
            rec_f0.append(f0), rec_f1.append(f1), rec_e.append(e), rec_s.append(s_now)
            k_stop = k
            break
        # push along the true tangent (1, 0), -K_h e along its normal
        # n = (-0, 1), e the true error d_h ticks before
        true_ring_e[k % (dh + 1)] = e
        eh = true_ring_e[(k - dh) % (dh + 1)] if k >= dh else 0.0
        ke = Kh * eh
        g0 = push * 1.0 + ke * 0.0
        g1 = push * 0.0 + (-ke) * 1.0
        if op is not None:  # models.operators: f_op = -(z0 y + s) n
            e_arr = np.array([e])
            z0, s_op = op.free(k, e_arr)
            s_op = float(s_op[0])
            if z0 is None:  # the arm of the error before the tick
                g0, g1 = g0 - s_op * -0.0, g1 - s_op * 1.0
            else:
                z0 = float(z0[0])
                if d:  # y[k]: the command d ticks old
                    q0, q1 = vq[0]
                    y_op = q0 * -0.0 + q1 * 1.0
                else:
                    y_op = _hand_velocity(g0, g1, z0, s_op, c * ct, applied)
                w = z0 * y_op + s_op
                g0, g1 = g0 - w * -0.0, g1 - w * 1.0
        elif arm:
            if e_hist is None:
                e_hist = (e, e)
            e1, e2 = e_hist
            fa = -((M * ((e - (e1 + e1)) + e2)) / TT + (Bd * (e - e1)) / T + Ka * e)
            e_hist = (e, e1)
            g0 = g0 + fa * -0.0
            g1 = g1 + fa * 1.0
        fs, v = sensed_and_applied(g0, g1)
        if filt:
            yf = fs
        if mass:
            vm = v
        if d:
            va0, va1 = vq.popleft()
            vq.append(v)
        else:
            va0, va1 = v
        if op is not None:  # the hand velocity of this tick
            op.commit(k, np.array([va0 * -0.0 + va1 * 1.0]), e_arr)
        if recording:
            rec_t.append(k * T), rec_x.append(x), rec_y.append(y)
            rec_f0.append(g0), rec_f1.append(g1), rec_e.append(e), rec_s.append(s_now)
        x, y = x + T * va0, y + T * va1
        f0, f1 = g0, g1
        if bar is not None:
            bar.update(1)
        k += 1
    rec = _Recorder(n_ticks, stride, 1, 2, 2, pad=1)
    n = len(rec_t)
    rec.time[:n] = rec_t
    rec.states[:n, 0, 0], rec.states[:n, 1, 0] = rec_x, rec_y
    rec.forces[:n, 0, 0], rec.forces[:n, 1, 0] = rec_f0, rec_f1
    rec.errors[:n, 0], rec.extra[:n, 0] = rec_e, rec_s
    rec.i = n
    time_, states, forces, errors, s_rec = rec.arrays()
    return dict(time=time_, states=states, tool=rec.padded(), forces=forces,
                errors=errors, s=s_rec, diverged=np.array([diverged]),
                divergence_time=np.array([div_time]),
                end_time=np.array([end_time]), done=np.array([done]),
                n_ticks=k_stop, T=T)
