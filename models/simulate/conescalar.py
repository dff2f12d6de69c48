"""The cone's generic tick loop for one member on Python floats:
:func:`models.simulate.rcmloop._run_rcm` for a batch of one with the joint
hold, encoders without noise or quantisation, no arm, controller element or
velocity lag (:func:`cone_scalar_applies`): the paper's runs of Figs. 2-5
(:func:`models.simulate.paper_rcm_runs`).

Every quantity is the same IEEE double operation, in the same order, as the
generic loop's numpy calls on arrays of one element:

* ``+ - * /``, ``sqrt`` and Python's ``%`` (numpy's remainder: ``fmod``
  and the same sign fix) are the same operations on floats;
* ``sin``, ``cos``, ``hypot`` and ``arctan2`` are numpy's own ufuncs called
  on one number (the same inner loop as on an array of one element);
* the dot product with the cone's constant direction ``e_z = (0, 0, 1)``
  is ``((0 x_0 + 0 x_1) + x_2) + 0`` whatever order einsum sums in (the
  zero components' products are signed zeros or NaN, and einsum adds its
  sum to a zeroed output), and the law's other dot product is einsum's own
  call on the same ``(1, 3)`` arrays (:func:`models.fixture._dot_c`);
* ``np.maximum``'s NaN propagation and the zero-safe divisions of
  :func:`models.fixture._unit_c` are written out; the operator's random
  signals (push, tremor, force noise) are the generic loop's
  (:class:`models.users._HumanSignals`).

tests/test_cone_loop.py compares the two loops bitwise.
"""

from __future__ import annotations

import math

import numpy as np

from .. import fixture as _fixture
from ..fixture import _EPS, _unit_c
from ..tasks import tool_axis
from ..users import _HumanSignals
from .results import _Recorder

__all__ = []

_DOT = "...i,...i->..."
_sin, _cos, _hypot, _atan2 = np.sin, np.cos, np.hypot, np.arctan2


def cone_scalar_applies(cone, robot, sensor, user, human, B, ctl):
    """True when :func:`_run_rcm_scalar` runs the cone loop (module
    docstring); the law and the geometry must be the package's own."""
    from .. import tasks as _tasks
    from . import rcmloop as core

    return (B == 1 and robot.joint_hold == "joint" and robot.lag_alpha == 1.0
            and sensor.noise == 0 and sensor.resolution == 0
            and not (ctl is not None and (ctl.filters or ctl.has_mass))
            and not (user == "human" and human.has_arm)
            and core._velocity_single is _fixture._velocity_single
            and core.tool_axis is _tasks.tool_axis
            and core.euler_xyz_rates is _tasks.euler_xyz_rates
            and all(getattr(type(cone), m) is getattr(_tasks.RcmCone, m)
                    for m in ("cone_error", "error_vector", "closest_direction")))


def _f(x):
    """A numpy result on one number as a float."""
    return float(x)


def _maximum(a, b):
    """``np.maximum(a, b)`` of two floats (a NaN in either is returned)."""
    return a if (a >= b or a != a) else b


def _unit3(g0, g1, g2):
    """:func:`models.fixture._unit_c` of a 3-vector."""
    amax = _maximum(_maximum(abs(g0), abs(g1)), abs(g2))
    if amax > 0:
        g0, g1, g2 = g0 / amax, g1 / amax, g2 / amax
    else:
        g0 = g1 = g2 = 0.0
    nrm = math.sqrt((g0 * g0 + g1 * g1) + g2 * g2)
    if nrm > 0:
        return g0 / nrm, g1 / nrm, g2 / nrm
    return 0.0, 0.0, 0.0


def _dot_ez(x0, x1, x2):
    """``_dot_c(e_z, x)`` (einsum's sum, exact in any order; module
    docstring)."""
    return ((0.0 * x0 + 0.0 * x1) + 1.0 * x2) + 0.0


def _law(f, terms, c, ct, kd):
    """:func:`models.fixture._velocity_single` with ``terms`` for the
    direction ``e_z`` (eq. 8 with eq. 11) of one member."""
    f0, f1, f2 = f
    uK0, uK1, uK2, k1, kb = terms
    dot = _dot_ez(f0, f1, f2)
    fD0, fD1, fD2 = 0.0 * dot, 0.0 * dot, 1.0 * dot
    fn = math.sqrt((f0 * f0 + f1 * f1) + f2 * f2)
    a = kd * fn
    g0, g1, g2 = k1 * fD0 + a * uK0, k1 * fD1 + a * uK1, k1 * fD2 + a * uK2
    zero = math.sqrt((g0 * g0 + g1 * g1) + g2 * g2) <= (3 * _EPS) * (fn * kb)
    gu0, gu1, gu2 = _unit3(g0, g1, g2)
    if zero:  # gu * ~zero: times 0.0
        gu0, gu1, gu2 = gu0 * 0.0, gu1 * 0.0, gu2 * 0.0
    dot = float(np.einsum(_DOT, np.array([[gu0, gu1, gu2]]),
                          np.array([[f0, f1, f2]]))[0])
    fD0, fD1, fD2 = gu0 * dot, gu1 * dot, gu2 * dot
    return (((f0 - fD0) * ct + fD0) * c, ((f1 - fD1) * ct + fD1) * c,
            ((f2 - fD2) * ct + fD2) * c)


def _run_rcm_scalar(cone, robot, sensor, user, human, P, timing, n_ticks,
                    stride, bound, rngs, member_rng, bar, n_rev):
    """:func:`models.simulate.rcmloop._run_rcm` for one member on floats (see
    the module docstring); the same dictionary."""
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    c, ct, kd, F, Kh = (float(P[k][0]) for k in ("c", "c_tau", "k_d", "force",
                                                  "human_gain"))
    s_err = sensor.error_scale
    is_human = user == "human"
    sees_true = is_human and human.sees == "true"
    q0 = cone.initial_joints(P["initial_error"])
    t1, t2, t3 = (float(q0[0, i]) for i in (3, 4, 5))
    D = np.zeros((3, 1))
    D[2] = 1.0
    du0 = _unit_c(D)
    if not (du0[0, 0] == 0.0 and du0[1, 0] == 0.0 and du0[2, 0] == 1.0):
        raise RuntimeError("the cone's unit direction is not e_z")  # never
    half = cone.half_angle
    sg, cg = math.sin(half), math.cos(half)  # RcmCone.closest_direction's
    k1 = 1.0 - kd
    R = L + dh // N + 3
    ring_u = [(0.0, 0.0, 0.0)] * R
    ring_e = [0.0] * R
    ring_phi = [(0.0, 0.0, 0.0)] * R
    if is_human:
        sig = _HumanSignals(human, P["force"], 3, T, rngs, member_rng)
        sig.start_push(N * T)
        trem = human.tremor > 0
        S = tuple(float(v) for v in sig.trem_x0[:, 0])
        C = tuple(float(v) for v in sig.trem_x1[:, 0])
        c2t = float(np.ravel(sig.trem_c2)[0])
        true_ring_e = [0.0] * (dh + 1)
    chunk = N * max(1, 2048 // N)
    noise = None
    vbuf = [(0.0, 0.0, 0.0)] * (d + 1)
    diverged = done = False
    div_time, end_time = math.inf, math.nan
    az_total = 0.0
    z = tool_axis(np.array([t1]), np.array([t2]))
    az_prev = _f(np.arctan2(z[1], z[0])[0])
    rho0 = np.hypot(z[0], z[1])
    ephi0 = (_f(np.where(rho0 > 0, -z[1] / np.where(rho0 > 0, rho0, 1.0), 0.0)[0]),
             _f(np.where(rho0 > 0, z[0] / np.where(rho0 > 0, rho0, 1.0), 1.0)[0]), 0.0)
    target = None if n_rev is None else 2.0 * math.pi * n_rev
    pi, twopi = math.pi, 2 * math.pi
    f = (0.0, 0.0, 0.0)
    fb = (0.0, 0.0, 0.0)
    terms = v_frame = push = None
    recs = []
    k_stop = n_ticks
    for k in range(n_ticks + 1):
        c1, s1 = _f(_cos(t1)), _f(_sin(t1))
        c2, s2 = _f(_cos(t2)), _f(_sin(t2))
        zx, zy, zz = s2 + 0.0 * t1, -s1 * c2, c1 * c2
        rho = _f(_hypot(zx, zy))
        e_true = _f(_atan2(rho, zz)) - half
        if rho > 0:
            ephi = (-zy / rho, zx / rho, 0.0)
        else:
            ephi = (0.0, 1.0, 0.0)
        az = _f(_atan2(zy, zx))
        az_total += ((az - az_prev) + pi) % twopi - pi
        az_prev = az
        stop = False
        if not diverged and not done:
            if not (abs(e_true) <= bound and abs(c2) >= 1e-3):
                diverged, div_time, stop = True, k * T, True
            elif target is not None and abs(az_total) >= target:
                done, end_time, stop = True, k * T, True
        if k % chunk == 0 and k < n_ticks:
            K = min(chunk, n_ticks - k)
            k0 = k
            if is_human:
                noise = sig.noise_chunk(K)
        if k % N == 0:
            j = k // N
            # RcmCone.error_vector: z x n, n on the cone at the azimuth of z
            if rho > 0:
                cphi, sphi = zx / rho, zy / rho
            else:
                cphi, sphi = 1.0, 0.0
            nx, ny, nz = sg * cphi, sg * sphi, cg + 0.0 * cphi
            slot = j % R
            ring_u[slot] = ((zy * nz - zz * ny) * s_err, (zz * nx - zx * nz) * s_err,
                            (zx * ny - zy * nx) * s_err)
            ring_e[slot] = e_true
            ring_phi[slot] = ephi
            jf = j - L
            u0, u1, u2 = ring_u[jf % R] if jf >= 0 else (0.0, 0.0, 0.0)
            # _frame_terms with unit(D) = e_z: u - e_z (e_z . u), k1 + k_d |u|
            dot = _dot_ez(u0, u1, u2)
            terms = (u0 - 0.0 * dot, u1 - 0.0 * dot, u2 - 1.0 * dot, k1,
                     k1 + kd * math.sqrt((u0 * u0 + u1 * u1) + u2 * u2))
            if is_human:
                push = float(sig.next_push()[0])
            else:
                f = (F * 0.0, F * 0.0, F * 1.0)  # F about the cone axis
                v_frame = _law(f, terms, c, ct, kd)
        if k == n_ticks or stop:
            recs.append((k * T, t1, t2, t3, f, e_true, az_total))
            k_stop = k
            break
        if is_human:
            if sees_true:
                true_ring_e[k % (dh + 1)] = e_true
                eh = true_ring_e[(k - dh) % (dh + 1)] if k >= dh else 0.0
                m = -Kh * eh
                fb = (m * ephi[0], m * ephi[1], m * ephi[2])
            elif k % N == 0 or (k - dh) % N == 0:
                jh = (k - dh) // N - L
                eh = ring_e[jh % R] if (k >= dh and jh >= 0) else 0.0
                jf = k // N - L
                ph = ring_phi[jf % R] if jf >= 0 else ephi0
                m = -Kh * eh
                fb = (m * ph[0], m * ph[1], m * ph[2])
            f = (push * 0.0 + fb[0], push * 0.0 + fb[1], push * 1.0 + fb[2])
            if trem:
                f = (f[0] + S[0], f[1] + S[1], f[2] + S[2])
                S, C = C, (c2t * C[0] - S[0], c2t * C[1] - S[1], c2t * C[2] - S[2])
            if noise is not None:
                nz_ = noise[k - k0]
                f = (f[0] + float(nz_[0, 0]), f[1] + float(nz_[1, 0]),
                     f[2] + float(nz_[2, 0]))
            v = _law(f, terms, c, ct, kd)
        else:
            v = v_frame
        if k % stride == 0:
            recs.append((k * T, t1, t2, t3, f, e_true, az_total))
        if d:
            vbuf[k % (d + 1)] = v
            wx, wy, wz = vbuf[(k + 1) % (d + 1)]
        else:
            wx, wy, wz = v
        # euler_xyz_rates with this tick's sin/cos of t1, t2
        r2 = c1 * wy + s1 * wz
        r3 = (c1 * wz - s1 * wy) / c2
        r1 = wx - s2 * r3
        t1, t2, t3 = t1 + T * r1, t2 + T * r2, t3 + T * r3
        if bar is not None and k % 256 == 255:
            bar.update(256)
    if bar is not None:
        bar.update(k_stop - bar.n)
    rec = _Recorder(n_ticks, stride, 1, 6, 3)
    n = len(recs)
    rec.time[:n] = [r[0] for r in recs]
    rec.states[:n, :3, 0] = 0.0
    for i in range(3):
        rec.states[:n, 3 + i, 0] = [r[1 + i] for r in recs]
        rec.forces[:n, i, 0] = [r[4][i] for r in recs]
    rec.errors[:n, 0] = [r[5] for r in recs]
    rec.extra[:n, 0] = [r[6] for r in recs]
    rec.i = n
    time_, states, forces, errors, az_rec = rec.arrays()
    tool = np.stack(tool_axis(states[..., 3], states[..., 4]), axis=-1)
    return dict(time=time_, states=states, tool=tool, forces=forces,
                errors=errors, azimuth=az_rec, diverged=np.array([diverged]),
                divergence_time=np.array([div_time]), end_time=np.array([end_time]),
                done=np.array([done]), n_ticks=k_stop, T=T)
