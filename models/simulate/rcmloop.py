"""The simulator's generic tick loop of the RCM cone (the reference,
:func:`_run_rcm`): the x-y-z Euler angles (eq. 14) advanced by the exact
rotation of each servo tick, the fixture law eqs. (8) and (11) with the
cone's preferred direction (eq. 12), the operator's signals and the servo
delay line.  One member with the joint hold runs on Python floats
(:mod:`models.simulate.conescalar`, bitwise this loop) and the canonical
configuration through :mod:`models.simulate.cone`; the path task's loop is
:mod:`models.simulate.core`'s."""

from __future__ import annotations

import math

import numpy as np

from .. import fixture as _fixture
from ..fixture import _last, _norm_c, _unit_c, _velocity_single
from ..tasks import euler_xyz_from_matrix, euler_xyz_rates, tool_axis
from ..controller import _dg_unit, _mass_step, _rotate_z
from ..users import _HumanSignals
from .core import _any, _batch_status, _c0, _noise_draws
from .results import _Recorder

__all__ = []

# One member on the cone with the joint hold, no arm, controller element,
# lag or encoder noise (models.simulate.conescalar) runs on Python floats,
# bitwise this module's loop; False forces the numpy loop.
_SCALAR_CONE = True


# --------------------------------------------------------------------------
# RCM task
# --------------------------------------------------------------------------
def _euler_matrix(t1, t2, t3):
    """:func:`models.tasks.euler_xyz_matrix` of (B,) angles: the same
    matrices ``rot_x(t1)``, ``rot_y(t2)``, ``rot_z(t3)`` (elements, signed
    zeros and C layout) written into zeroed (B, 3, 3) arrays instead of
    stacked from broadcast rows, and the same two products."""
    B = t1.shape[0]
    Rx, Ry, Rz = np.zeros((B, 3, 3)), np.zeros((B, 3, 3)), np.zeros((B, 3, 3))
    c, s = np.cos(t1), np.sin(t1)
    Rx[:, 0, 0] = 1.0
    Rx[:, 1, 1], Rx[:, 1, 2], Rx[:, 2, 1], Rx[:, 2, 2] = c, -s, s, c
    c, s = np.cos(t2), np.sin(t2)
    Ry[:, 0, 0], Ry[:, 0, 2], Ry[:, 2, 0], Ry[:, 2, 2] = c, s, -s, c
    Ry[:, 1, 1] = 1.0
    c, s = np.cos(t3), np.sin(t3)
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1] = c, -s, s, c
    Rz[:, 2, 2] = 1.0
    return Rx @ Ry @ Rz


def _rotation_step(t1, t2, t3, w, T):
    """Euler angles after the exact rotation ``exp(T [w]x)`` (base frame)."""
    R = _euler_matrix(t1, t2, t3)                         # (B, 3, 3)
    wn = np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    th = wn * T
    safe = wn > 0
    ax = np.where(safe, w / np.where(safe, wn, 1.0), 0.0)  # (3, B)
    K = np.zeros((wn.size, 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -ax[2], ax[1]
    K[:, 1, 0], K[:, 1, 2] = ax[2], -ax[0]
    K[:, 2, 0], K[:, 2, 1] = -ax[1], ax[0]
    Rs = np.eye(3) + np.sin(th)[:, None, None] * K \
        + (1.0 - np.cos(th))[:, None, None] * (K @ K)      # Rodrigues
    n1, n2, n3 = euler_xyz_from_matrix(Rs @ R)

    def unwrap(new, old):
        return old + (new - old + math.pi) % (2 * math.pi) - math.pi

    return unwrap(n1, t1), n2, unwrap(n3, t3)


def _run_rcm(cone, robot, sensor, user, human, P, timing, n_ticks, stride,
             bound, rngs, member_rng, bar, n_rev, ctl=None):
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    B = P["c"].size
    from .conescalar import _run_rcm_scalar, cone_scalar_applies

    if _SCALAR_CONE and cone_scalar_applies(cone, robot, sensor, user, human, B, ctl):
        # one member with the joint hold: the same operations on floats
        return _run_rcm_scalar(cone, robot, sensor, user, human, P, timing,
                               n_ticks, stride, bound, rngs, member_rng, bar, n_rev)
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    is_human = user == "human"
    sees_true = is_human and human.sees == "true"
    arm = is_human and human.has_arm
    q0 = cone.initial_joints(P["initial_error"])
    t1, t2, t3 = q0[:, 3].copy(), q0[:, 4].copy(), q0[:, 5].copy()
    noisy = sensor.noise > 0 or sensor.resolution > 0
    Dt = np.zeros((3, B))
    Dt[2] = 1.0  # eq. (12), base z (the tool-frame form eq. (13) rotates
    # D, u and f alike, which leaves the law's output unchanged up to R_xyz)
    du0 = _unit_c(Dt)  # the unit direction of _frame_terms, never changed
    k1 = 1.0 - kd
    R = L + dh // N + 3
    ring_u = np.zeros((R, 3, B))
    ring_e = np.zeros((R, B))
    ring_phi = np.zeros((R, 3, B))
    zero3 = np.zeros((3, B))
    zeroB = np.zeros(B)
    sig = _HumanSignals(human, F, 3, T, rngs, member_rng) if is_human else None
    if is_human:
        sig.start_push(N * T)  # the push magnitude changes at the frame rate
    if is_human:
        trem = human.tremor > 0
        S, C = sig.trem_x0.copy(), sig.trem_x1.copy()  # tremor x[k], x[k+1]
        true_ring_e = np.zeros((dh + 1, B))
        e_hist = None
        lever2 = human.lever_arm ** 2
    chunk = N * max(1, 2048 // N)
    noise = None
    enc_noise = None
    # controller elements (models.controller), in the frame turned by the
    # tool's azimuth about the cone axis
    filt = ctl is not None and ctl.filters and is_human
    mass = ctl is not None and ctl.has_mass
    if filt:
        beta_f = ctl.filter_gain(T)
        y_f = None
    if mass:
        m_e1, m_e2 = ctl.mass_factors(T, c, ct)
        v_m = None
    vbuf = np.zeros((d + 1, 3, B))
    alpha = robot.lag_alpha
    vlag = np.zeros((3, B)) if alpha < 1.0 else None
    joint_hold = robot.joint_hold == "joint"
    active, all_active, diverged, div_time, done, end_time = _batch_status(B)
    az_total = np.zeros(B)
    z = tool_axis(t1, t2)
    az_prev = np.arctan2(z[1], z[0])
    # the tick's geometry and law on fewer numpy calls (models.simulate.
    # conetick: bitwise the calls below) while those are the package's own
    # (tests replace _velocity_single) and the cone is an RcmCone's
    from .. import tasks as _tasks
    from .conetick import _ConeGeometry, _ConeLaw

    lean = (tool_axis is _tasks.tool_axis
            and euler_xyz_rates is _tasks.euler_xyz_rates
            and all(getattr(type(cone), m) is getattr(_tasks.RcmCone, m)
                    for m in ("cone_error", "error_vector", "closest_direction")))
    geo = _ConeGeometry(cone, B) if lean else None
    law = _ConeLaw(du0, c, ct, kd) \
        if lean and _velocity_single is _fixture._velocity_single else None
    du0_last = _last(du0)
    T_ = _c0(T)
    rho0 = np.hypot(z[0], z[1])
    ephi0 = np.zeros((3, B))  # azimuthal direction at the start
    ephi0[0] = np.where(rho0 > 0, -z[1] / np.where(rho0 > 0, rho0, 1.0), 0.0)
    ephi0[1] = np.where(rho0 > 0, z[0] / np.where(rho0 > 0, rho0, 1.0), 1.0)
    target = None if n_rev is None else 2.0 * math.pi * n_rev
    rec = _Recorder(n_ticks, stride, B, 6, 3)
    state6 = np.zeros((6, B))
    f = np.zeros((3, B))
    fb = np.zeros((3, B))
    v_frame = None
    terms = None
    k_stop = n_ticks
    for k in range(n_ticks + 1):
        if geo is not None:
            zx, zy, zz, e_true, rho, okr, ephi = geo.tick(t1, t2)
            c2 = geo.c2
        else:
            zx, zy, zz = tool_axis(t1, t2)
            e_true = cone.cone_error(zx, zy, zz)
            rho = np.hypot(zx, zy)
            okr = rho > 0
            ephi = np.zeros((3, B))  # azimuthal unit vector e_z x e_r
            ephi[0] = np.where(okr, -zy / np.where(okr, rho, 1.0), 0.0)
            ephi[1] = np.where(okr, zx / np.where(okr, rho, 1.0), 1.0)
            c2 = np.cos(t2)
        # revolutions, divergence
        az = np.arctan2(zy, zx)
        if geo is not None:
            az_total += geo.unwrap(az, az_prev)
        else:
            az_total += (az - az_prev + math.pi) % (2 * math.pi) - math.pi
        az_prev = az
        bad = active & ~((np.abs(e_true) <= bound) & (np.abs(c2) >= 1e-3))
        changed = False
        if _any(bad):
            diverged |= bad
            div_time[bad] = k * T
            changed = True
        if target is not None:
            fin = active & ~bad & (np.abs(az_total) >= target)
            if _any(fin):
                done |= fin
                end_time[fin] = k * T
                changed = True
        if changed:
            active = ~(diverged | done)
            all_active = bool(active.all())
        if k % chunk == 0 and k < n_ticks:
            K = min(chunk, n_ticks - k)
            k0 = k
            noise, enc_noise = _noise_draws(K, sig, sensor, N, rngs, member_rng)
        frame = k % N == 0
        if frame:
            j = k // N
            if noisy:
                m1, m2 = t1, t2
                if sensor.noise > 0:
                    nz = enc_noise[(k - k0) // N]
                    m1, m2 = m1 + nz[0], m2 + nz[1]
                m1, m2 = sensor.quantise(m1), sensor.quantise(m2)
                mz = tool_axis(m1, m2)
                em = cone.cone_error(*mz)
                mrho = np.hypot(mz[0], mz[1])
                ok = mrho > 0
                mphi = np.zeros((3, B))
                mphi[0] = np.where(ok, -mz[1] / np.where(ok, mrho, 1.0), 0.0)
                mphi[1] = np.where(ok, mz[0] / np.where(ok, mrho, 1.0), 1.0)
            else:
                mz, em, mphi = (zx, zy, zz), e_true, ephi
            slot = j % R
            if geo is not None and not noisy:
                geo.error_vector(zx, zy, zz, rho, okr, ephi, ring_u[slot])
            else:
                ring_u[slot] = cone.error_vector(*mz)  # eq. (16): z x n
            ring_u[slot] *= s_err
            ring_e[slot] = em
            ring_phi[slot] = mphi
            jf = j - L
            u = ring_u[jf % R] if jf >= 0 else zero3
            # _frame_terms(Dt, u, kd) with unit(Dt) formed once (Dt is
            # constant): the same operations on the same numbers (_dot_c's
            # einsum, the component-last copy of du0 made once)
            dot = np.einsum("...i,...i->...", du0_last, _last(u))
            terms = (du0, u - du0 * dot, k1, k1 + kd * _norm_c(u))
            if is_human:
                push = sig.next_push()
            else:
                f = F * Dt  # perfect user: F about the cone axis
                v_frame = law(f, terms) if law is not None else \
                    _velocity_single(f, Dt, c, ct, kd, terms)
        if k == n_ticks or (not all_active and not _any(active)):
            state6[3], state6[4], state6[5] = t1, t2, t3
            rec.add(k * T, state6, f, e_true, az_total)
            k_stop = k
            break
        if is_human:
            # push about the cone axis; corrective torque -K_h e about the
            # azimuthal direction seen now, e the error seen d_h ticks earlier
            if sees_true:
                slot = k % (dh + 1)
                true_ring_e[slot] = e_true
                eh = true_ring_e[(k - dh) % (dh + 1)] if k >= dh else zeroB
                fb = (-Kh * eh) * ephi
            elif frame or (k - dh) % N == 0:
                jh = (k - dh) // N - L
                eh = ring_e[jh % R] if (k >= dh and jh >= 0) else zeroB
                jf = k // N - L
                fb = (-Kh * eh) * (ring_phi[jf % R] if jf >= 0 else ephi0)
            f = push * Dt + fb
            if trem:
                f = f + S
                S, C = C, sig.trem_c2 * C - S
            if noise is not None:
                f = f + noise[k - k0]
            if arm:
                if e_hist is None:
                    e_hist = (e_true.copy(), e_true.copy())
                e1, e2 = e_hist
                fa = -lever2 * (human.arm_mass * (e_true - 2.0 * e1 + e2) / (T * T)
                                + human.arm_damping * (e_true - e1) / T
                                + human.arm_stiffness * e_true)
                e_hist = (e_true.copy(), e1)
                f = f + fa * ephi
            fs = f
            if filt:  # the reading in the azimuthal frame
                fz = _rotate_z(f, -az)
                y_f = fz if y_f is None else y_f + beta_f * (fz - y_f)
                fs = _rotate_z(y_f, az)
            v = law(fs, terms) if law is not None else \
                _velocity_single(fs, Dt, c, ct, kd, terms)
        else:
            fs = f
            v = v_frame
        if mass:  # rendered velocity kept in the azimuthal frame
            if v_m is None:
                v_m = _rotate_z(v, -az)
            else:
                v = _mass_step(_rotate_z(v_m, az), v,
                               law.dg_unit(fs, terms) if law is not None
                               else _dg_unit(fs, Dt, kd, terms), m_e1, m_e2)
                v_m = _rotate_z(v, -az)
        if k % stride == 0:
            state6[3], state6[4], state6[5] = t1, t2, t3
            rec.add(k * T, state6, f, e_true, az_total)
        if d:
            vbuf[k % (d + 1)] = v
            va = vbuf[(k + 1) % (d + 1)]
        else:
            va = v
        if vlag is not None:
            vlag += alpha * (va - vlag)
            va = vlag
        if not all_active:
            va = va * active
        if joint_hold:
            if geo is not None:  # sin/cos of t1, t2 from this tick's geometry
                r1, r2, r3 = geo.rates(va[0], va[1], va[2])
            else:
                r1, r2, r3 = euler_xyz_rates(t1, t2, va[0], va[1], va[2])
            t1 = t1 + np.multiply(T_, r1)
            t2 = t2 + np.multiply(T_, r2)
            t3 = t3 + np.multiply(T_, r3)
        else:
            t1, t2, t3 = _rotation_step(t1, t2, t3, va, T)
        if bar is not None and k % 256 == 255:
            bar.update(256)
    if bar is not None:
        bar.update(k_stop - bar.n)
    time_, states, forces, errors, az_rec = rec.arrays()
    tool = np.stack(tool_axis(states[..., 3], states[..., 4]), axis=-1)
    return dict(time=time_, states=states, tool=tool, forces=forces,
                errors=errors, azimuth=az_rec, diverged=diverged,
                divergence_time=div_time, end_time=end_time, done=done,
                n_ticks=k_stop, T=T)


