"""The RCM cone's lean tick loop for the canonical configuration: the
rotation held exactly over each tick (``joint_hold="twist"``), encoders
read every tick, no sensor noise or quantisation, no velocity lag, no
controller dynamics, and the perfect user or the canonical operator (no
push variation, tremor, force noise or arm; the true error seen).  This
is what :func:`analysis.validate.validate_boundaries` simulates on the
cone (``simulate(..., canonical=True)``), and it costs 3-4 times less a
tick than the generic loop :func:`models.simulate.rcmloop._run_rcm`, whose
model it computes with the same formulas written out on the components
(see ``models.simulate.run._FAST_CONE``).

The same model, term by term, as the generic loop:

* tool axis ``z = R e_z = (s2, -s1 c2, c1 c2)`` of the x-y-z Euler angles
  (eq. 14), cone error ``atan2(|z_xy|, z_z) - gamma``;
* error vector ``z x n`` (eq. 16) scaled by the error unit, the fixture law
  eqs. (8) and (11) with ``D = e_z`` (eq. 12) written out on its
  components (``[D] f = (0, 0, f_z)``, ``<D> u = (u_x, u_y, 0)``), with its
  degenerate-direction guard;
* the operator's push about the cone axis and ``-K_h e`` about the
  azimuthal direction, ``e`` the true error ``d_h`` ticks earlier;
* the servo delay line, then the exact rotation ``exp(T [w]x)``
  (Rodrigues) composed with ``R = Rx Ry Rz`` and the Euler angles read back
  (``theta1``, ``theta3`` unwrapped to the previous tick's branch).

The differences from the generic loop are rounding: the 3x3 products are
sums written out instead of ``matmul`` (which may fuse multiply-adds), and
``a . f`` is summed left to right instead of by ``einsum``.  The states
agree to about 1e-15 rad a tick; the test (tests/test_cone_loop.py) runs
both loops on the validation's cone trials and requires 1e-12.
"""

from __future__ import annotations

import math

import numpy as np

from ..fixture import _EPS
from ..tasks import euler_xyz_matrix
from .core import _batch_status

__all__ = []


def cone_loop_applies(user, human, robot, sensor, N, ctl, stride):
    """True when :func:`_run_rcm_canonical` computes the run (the
    configuration of the module docstring, recorded every tick)."""
    if user == "human" and not human.is_canonical:
        return False
    if ctl is not None and (ctl.filters or ctl.has_mass):
        return False
    return (robot.joint_hold == "twist" and robot.lag_alpha == 1.0 and N == 1
            and stride == 1 and sensor.noise == 0 and sensor.resolution == 0)


def _run_rcm_canonical(cone, robot, sensor, user, human, P, timing, n_ticks,
                       stride, bound, n_rev, bar=None):
    """The canonical cone run (module docstring); arguments and result as
    :func:`models.simulate.rcmloop._run_rcm` (``stride`` must be 1: the Euler
    angles are read back from the recorded orientations after the run)."""
    if stride != 1:
        raise ValueError(f"record_stride={stride} (the lean cone loop records every tick)")
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    B = P["c"].size
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    is_human = user == "human"
    gamma = cone.half_angle
    sg, cg = math.sin(gamma), math.cos(gamma)
    q0 = cone.initial_joints(P["initial_error"])
    # the orientation R = Rx(t1) Ry(t2) Rz(t3), components first (3, 3, B)
    Rm = np.ascontiguousarray(np.moveaxis(
        euler_xyz_matrix(q0[:, 3], q0[:, 4], q0[:, 5]), 0, -1))
    k1 = 1.0 - kd
    tol_zero = 3 * _EPS  # len(f) * eps, as models.fixture._velocity_single
    # |e| <= bound keeps the tool axis within gamma + bound of the cone axis,
    # so |cos theta2| >= z_z >= cos(gamma + bound): the generic loop's test
    # |cos theta2| >= 1e-3 is implied when that exceeds it
    check_c2 = not math.cos(gamma + bound) > 2e-3
    R = L + 3
    ring_u = np.zeros((R, 2, B))   # (u_x, u_y) of eq. (16); u_z = 0
    zero2 = np.zeros((2, B))
    zeroB = np.zeros(B)
    true_ring_e = np.zeros((dh + 1, B)) if is_human else None
    vbuf = np.zeros((d + 1, 3, B))
    active, all_active, diverged, div_time, done, end_time = _batch_status(B)
    target = None if n_rev is None else 2.0 * math.pi * n_rev
    az_total = np.zeros(B)
    n_rec = n_ticks + 1
    q_rec = np.empty((n_rec, 5, B))   # R00, R01 and the tool axis R[:, 2]
    f_rec = np.empty((n_rec, 3, B))
    e_rec = np.empty((n_rec, B))
    az_rec = np.empty((n_rec, B))     # the azimuth, summed after the run
    az_prev = np.arctan2(Rm[1, 2], Rm[0, 2])
    f = np.zeros((3, B))
    sgn = np.array([[cg], [-cg]])
    fz = np.broadcast_to(F, (B,))
    a_p = kd * F                      # k_d ||f|| of the perfect user
    g2_p = k1 * F                     # (1 - k_d) f_z
    tol_p = (tol_zero * F)
    Rs = np.empty((3, 3, B))
    g = np.empty((3, B))
    pi, two_pi = math.pi, 2 * math.pi
    k_stop = n_ticks
    for k in range(n_ticks + 1):
        z = Rm[:, 2]
        zx, zy, zz = z
        rho = np.hypot(zx, zy)
        e_true = np.arctan2(rho, zz)
        e_true -= gamma
        az = np.arctan2(zy, zx)
        if target is not None:
            dz = az - az_prev
            dz += pi
            dz %= two_pi
            dz -= pi
            az_total += dz
            az_prev = az
        ok = np.abs(e_true) <= bound
        if check_c2:
            ok &= np.hypot(zy, zz) >= 1e-3  # |cos theta2|
        changed = False
        if not ok.all():
            bad = active & ~ok
            if bad.any():
                diverged |= bad
                div_time[bad] = k * T
                changed = True
        if target is not None:
            fin = active & ~diverged & (np.abs(az_total) >= target)
            if fin.any():
                done |= fin
                end_time[fin] = k * T
                changed = True
        if changed:
            active = ~(diverged | done)
            all_active = bool(active.all())
        # encoders every tick: the error vector z x n of eq. (16), n on the
        # cone at the azimuth of z: (z_y cos g - z_z n_y, z_z n_x - z_x cos g,
        # 0), n_xy = sin(g) z_xy / |z_xy|
        if (rho > 0).all():
            nxy = z[:2] * (sg / rho)
        else:
            okr = rho > 0
            nxy = np.where(okr, z[:2] * (sg / np.where(okr, rho, 1.0)),
                           np.array([[sg], [0.0]]))
        ru = ring_u[k % R]
        np.multiply(z[1::-1], sgn, out=ru)       # (z_y cos g, -z_x cos g)
        t = zz * nxy
        ru[0] -= t[1]
        ru[1] += t[0]
        ru *= s_err
        u = ring_u[(k - L) % R] if k >= L else zero2
        kb = k1 + kd * np.hypot(u[0], u[1])       # (1 - k_d) + k_d ||u||
        q_rec[k, :2] = Rm[0, :2]
        q_rec[k, 2:] = z
        e_rec[k] = e_true
        az_rec[k] = az_total if target is not None else az
        if k == n_ticks or not active.any():
            if not is_human:
                f = np.zeros((3, B))
                f[2] = fz
            f_rec[k] = f
            k_stop = k
            break
        # eq. (8) with eq. (11), D = e_z: [D] f = (0, 0, f_z), <D> u = (u_x,
        # u_y, 0), D_g = (k_d ||f|| u_x, k_d ||f|| u_y, (1 - k_d) f_z), set
        # to 0 where ||D_g|| <= 3 eps ||f|| ((1 - k_d) + k_d ||u||)
        if is_human:
            # push F about the cone axis, -K_h e about the azimuthal
            # direction (-sin phi, cos phi, 0), e the true error d_h ticks ago
            true_ring_e[k % (dh + 1)] = e_true
            eh = true_ring_e[(k - dh) % (dh + 1)] if k >= dh else zeroB
            a = (-Kh * eh) / rho if (rho > 0).all() else np.where(
                rho > 0, (-Kh * eh) / np.where(rho > 0, rho, 1.0), 0.0)
            f = np.empty((3, B))
            np.multiply(a, -zy, out=f[0])
            np.multiply(a, zx, out=f[1])
            if not (rho > 0).all():
                f[1] = np.where(rho > 0, f[1], -Kh * eh)
            f[2] = fz
            f_rec[k] = f
            fn = np.hypot(np.hypot(f[0], f[1]), fz)
            np.multiply(kd * fn, u, out=g[:2])
            np.multiply(k1, fz, out=g[2])
            tol = tol_zero * fn
        else:
            np.multiply(a_p, u, out=g[:2])
            g[2] = g2_p
            tol = tol_p
        gn = np.hypot(np.hypot(g[0], g[1]), g[2])
        zero = gn <= tol * kb
        if zero.any():
            gn[zero] = np.inf        # D_g = 0 there
        gu = g / gn
        if is_human:
            p = gu[0] * f[0]
            p += gu[1] * f[1]
            p += gu[2] * fz
        else:
            p = gu[2] * fz
        gu *= p                      # [D_g] f
        if is_human:
            v = f - gu
        else:
            v = -gu
            v[2] += fz
        v *= ct
        v += gu
        v *= c
        if d:
            vbuf[k % (d + 1)] = v
            va = vbuf[(k + 1) % (d + 1)]
        else:
            va = v
        if not all_active:
            va = va * active
        Rm = _twist(Rm, va, T, Rs)
        if bar is not None and k % 256 == 255:
            bar.update(256)
    if bar is not None:
        bar.update(k_stop - bar.n)
    n = k_stop + 1
    if not is_human:
        f_rec[:n, 0] = 0.0
        f_rec[:n, 1] = 0.0
        f_rec[:n, 2] = fz
    return _finish(q_rec[:n], f_rec[:n], e_rec[:n], az_rec[:n], q0, T, target,
                   dict(diverged=diverged, divergence_time=div_time,
                        end_time=end_time, done=done, n_ticks=k_stop, T=T))


def _twist(Rm, w, T, Rs):
    """``exp(T [w]x) R`` for the orientations ``Rm`` (3, 3, B) and angular
    velocities ``w`` (3, B): Rodrigues' ``cos(th) I + sin(th) [a]x +
    (1 - cos th) a a^T`` (``a = w / |w|``, ``th = |w| T``; the identity where
    ``w = 0``) in the buffer ``Rs``, then the product."""
    wn = np.sqrt((w * w).sum(axis=0))
    if (wn > 0).all():
        a = w / wn
    else:
        safe = wn > 0
        a = np.where(safe, w / np.where(safe, wn, 1.0), 0.0)
    th = wn * T
    sn = np.sin(th)
    cth = np.cos(th)
    np.multiply(a[:, None], a[None], out=Rs)
    Rs *= 1.0 - cth
    r9 = Rs.reshape(9, -1)
    # rows of the flattened 3 x 3 (row-major) as views, not index lists (an
    # index-list update gathers, computes and scatters: ~5.5 us a call on
    # 72 members against ~1 us a view; the same additions)
    r9[0::4] += cth    # the diagonal (0, 4, 8)
    sa = a * sn
    r9[5:7] -= sa[:2]  # -a0 at (1, 2), -a1 at (2, 0)
    r9[1] -= sa[2]     # -a2 at (0, 1)
    r9[2:4] += sa[1:]  # +a1 at (0, 2), +a2 at (1, 0)
    r9[7] += sa[0]     # +a0 at (2, 1)
    return np.einsum("ijb,jkb->ikb", Rs, Rm)


def _finish(q, f, e, az, q0, T, target, out):
    """The run's records from the recorded orientations: the x-y-z Euler
    angles of each (as :func:`models.tasks.euler_xyz_from_matrix`),
    ``theta1`` and ``theta3`` unwrapped from tick to tick starting at the
    initial joints, the azimuth's revolutions summed tick by tick."""
    n, B = q.shape[0], q.shape[-1]
    r00, r01, r02, r12, r22 = (q[:, i] for i in range(5))
    t1 = np.arctan2(-r12, r22)
    t2 = np.arctan2(r02, np.hypot(r12, r22))
    t3 = np.arctan2(-r01, r00)
    t2[0] = q0[:, 4]
    for t, j in ((t1, 3), (t3, 5)):
        start = q0[:, j]
        off = 2 * math.pi * np.round((start - t[0]) / (2 * math.pi))
        t[:] = np.unwrap(t, axis=0)
        if np.any(off):
            t += off
        t[0] = start
    if target is None:
        dz = np.empty_like(az)
        dz[0] = 0.0
        dz[1:] = az[1:] - az[:-1]
        dz += math.pi
        dz %= 2 * math.pi
        dz -= math.pi
        dz[0] = 0.0
        az = np.cumsum(dz, axis=0)
    states = np.zeros((n, B, 6))
    states[..., 3], states[..., 4], states[..., 5] = t1, t2, t3
    c2 = np.cos(t2)
    tool = np.stack((np.sin(t2) + 0.0 * t1, -np.sin(t1) * c2, np.cos(t1) * c2),
                    axis=-1)
    out.update(time=np.arange(n) * T, states=states, tool=tool,
               forces=np.moveaxis(f, 1, -1), errors=e, azimuth=az)
    return out
