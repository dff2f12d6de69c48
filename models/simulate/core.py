"""The simulator's generic tick loop of the path task (the reference): one
servo tick at a time (:func:`_run_path`), with the camera, closest-point
and end-crossing helpers the frame loop (:mod:`models.simulate.fast`), the
line loops and the RCM cone's loop (:mod:`models.simulate.rcmloop`)
share."""

from __future__ import annotations

import collections

import numpy as np

from .. import fixture as _fixture
from ..fixture import _velocity_single
from ..tasks import LinePath
from ..controller import _dg_unit, _mass_step
from ..users import _HumanSignals
from .results import _Recorder

__all__ = []

_TOL_FACTOR = 1e-13  # closest-point tolerance, in wavelengths

# One member on the straight path with the canonical operator (with or
# without the arm, a models.operators arm or impedance, the force filter and
# virtual mass; models.simulate.linescalar.line_scalar_applies) runs on
# Python floats, bitwise this module's loop; False forces the numpy loop.
_SCALAR_LINE = True


# --------------------------------------------------------------------------
# path task
# --------------------------------------------------------------------------
def _all(m):
    """``m.all()`` of a boolean array from a comparison or a logical
    operation (each byte 0 or 1): no zero byte (a fraction of the
    reduction's cost on the simulator's small batches)."""
    return b"\x00" not in m.tobytes()


def _any(m):
    """``m.any()`` of such an array: a byte 1."""
    return b"\x01" in m.tobytes()


def _c0(v):
    """A Python number as a 0-d float64 array: the same value, so the same
    IEEE operation as with the Python float, at about half a numpy call's
    cost less on the simulator's small batches (no scalar conversion in
    the ufunc)."""
    return np.array(float(v))


def _path_closest(geom, px, py, guess, tol):
    """Closest point on flat arrays: (s, cx, cy, tx, ty, e)."""
    if isinstance(geom, LinePath):
        z = np.zeros_like(px)
        return px.copy(), px.copy(), z, z + 1.0, z.copy(), py.copy()
    return geom._solve(px, py, guess, tol)


def _closest_solver(geom, tol):
    """``closest(px, py, guess)`` = :func:`_path_closest` of ``geom``: on the
    sine path :class:`models.simulate.fast._SineClosest` (bitwise
    ``SinePath._solve`` with fewer numpy calls, tested against it in
    tests/test_simulate.py), as the frame loop uses."""
    from ..tasks import SinePath

    if isinstance(geom, SinePath):
        from .fast import _SineClosest

        return _SineClosest(geom, tol)
    return lambda px, py, guess: _path_closest(geom, px, py, guess, tol)


def _camera_reading(sensor, pos, cam_noise, frame):
    """The camera's tool position ``(x, y)`` of one frame: the true position
    plus the frame's row of ``cam_noise`` (when the sensor has noise), then
    quantised (when it has a resolution)."""
    mx, my = pos[0], pos[1]
    if sensor.noise > 0:
        nz = cam_noise[frame]
        mx, my = mx + nz[0], my + nz[1]
    if sensor.noise > 0 or sensor.resolution > 0:
        mx, my = sensor.quantise(mx), sensor.quantise(my)
    return mx, my


def _batch_status(B):
    """The run-status arrays every tick loop starts from, for ``B`` runs:
    ``(active, all_active, diverged, div_time, done, end_time)`` (all
    active, none diverged (time inf) or done (end time nan))."""
    return (np.ones(B, dtype=bool), True, np.zeros(B, dtype=bool), np.full(B, np.inf),
            np.zeros(B, dtype=bool), np.full(B, np.nan))


def _start_state(geom, P, B, L, N, dh):
    """The path loops' start, for ``B`` runs: ``(pos, start_cp, R, ring_t,
    ring_e, pre_t, zeroB)``.

    ``pos`` (2, B) is on the path's start point, offset by the initial error
    (m) along its left normal; ``start_cp`` the closest-point tuple ``(s,
    x, y, t_x, t_y, e)`` of the start (error 0); ``R = L + d_h // N + 3``
    frames of ring: ``ring_t`` (R, 2, B) the tangents and ``ring_e`` (R, B)
    the measured signed errors (m), unset; ``pre_t`` (2, B) the start's
    tangent (the fixture inputs before the first measurement arrives) and
    ``zeroB`` (B,) zeros.  ``L``, ``N`` and ``dh``: the sensor latency
    (frames), ticks per frame and the human delay (ticks).
    """
    sx0, sy0 = (float(v) for v in geom.point(geom.start))
    tx0, ty0 = (float(v) for v in geom.tangent(geom.start))
    e0 = P["initial_error"]
    pos = np.empty((2, B))
    pos[0] = sx0 - ty0 * e0
    pos[1] = sy0 + tx0 * e0
    start_cp = tuple(np.full(B, v) for v in (geom.start, sx0, sy0, tx0, ty0)) \
        + (np.zeros(B),)
    R = L + dh // N + 3
    ring_t = np.empty((R, 2, B))
    ring_e = np.empty((R, B))
    pre_t = np.empty((2, B))
    pre_t[0], pre_t[1] = tx0, ty0
    zeroB = np.zeros(B)
    return pos, start_cp, R, ring_t, ring_e, pre_t, zeroB


def _held_frame(j, L, R, ring_t, ring_e, pre_t, zeroB):
    """The fixture inputs held over frame ``j``: the tangent ``Dt`` (2, B)
    and the measured signed error ``ef`` (B,) of frame ``j - L`` (eq. 17's
    delayed measurement), from the rings of :func:`_start_state`; before
    that frame exists, the start's tangent and zero error."""
    jf = j - L
    if jf >= 0:
        return ring_t[jf % R], ring_e[jf % R]
    return pre_t, zeroB


def _error_input(s_err, ef, Dt, B):
    """The fixture's error input ``u = s (closest - tool) = -s e n`` (2, B),
    ``n = (-t_y, t_x)`` the left normal of the tangent ``Dt``, ``e`` the
    signed error ``ef`` (m) and ``s`` the error scale ``s_err``."""
    u = np.empty((2, B))
    u[0] = (s_err * ef) * Dt[1]
    u[1] = -(s_err * ef) * Dt[0]
    return u


def _servo_delayed(vhist, vblk, n, d):
    """The servo delay line over a block of ``n`` ticks: the velocities
    applied at its ticks (2, n, B), the commands ``d`` ticks old (the
    ``d`` commands of ``vhist`` (2, d, B) before the block's ``vblk``),
    and the new ``vhist``, the block's last ``d`` commands."""
    if d:
        cat = np.concatenate([vhist, vblk], axis=1)
        return cat[:, :n], cat[:, n:]
    return vblk, vhist


def _path_result(rec, diverged, div_time, end_time, done, k_stop, T):
    """The path loops' result dict, from their recorder ``rec``
    (:class:`models.simulate.results._Recorder`) and status arrays; the
    tool (x, y, 0) is the recorder's padded array, ``states`` a view of it."""
    time_, states, forces, errors, s_rec = rec.arrays()
    tool = rec.padded()
    return dict(time=time_, states=states, tool=tool, forces=forces,
                errors=errors, s=s_rec, diverged=diverged,
                divergence_time=div_time, end_time=end_time, done=done,
                n_ticks=k_stop, T=T)


def _noise_draws(K, sig, sensor, N, rngs, member_rng):
    """One chunk's random draws, in the loops' order: the operator's noise
    for ``K`` ticks (``sig.noise_chunk``, :class:`models.users._HumanSignals`;
    None without an operator, ``sig`` None) and the sensor's, ``K // N + 1``
    frames (the last tick's included) x 2 axes from each member's generator
    (None without sensor noise)."""
    noise = sig.noise_chunk(K) if sig is not None else None
    sens = None
    if sensor.noise > 0:
        nf = K // N + 1
        sens = np.stack([g.standard_normal((nf, 2)) for g in rngs],
                        axis=-1)[..., member_rng] * sensor.noise
    return noise, sens


def _end_time(s_now, prev_s, end, k, N, T, B):
    """Time (s) at which each run's path coordinate reached ``end`` (m),
    interpolated linearly between the previous frame's ``prev_s`` and this
    frame's ``s_now`` (the frame read at tick ``k``, ``N`` ticks of ``T``
    seconds a frame); 0 at ``k = 0``.  Shape ``(B,)`` (a read-only view)."""
    ds = s_now - prev_s
    frac = np.divide(end - prev_s, ds, out=np.ones(B), where=ds > 0)
    frac = np.clip(frac, 0.0, 1.0)
    t_cross = (k - N) * T + frac * N * T if k > 0 else 0.0
    return np.broadcast_to(t_cross, B)


def _guess(cp, px, py):
    """Start for a closest-point search: the closest point ``cp`` of an
    earlier frame advanced along its tangent by the tool's tangential
    offset.  The camera's search of frame ``j`` starts from the closest
    point of frame ``j - 2`` (the path's start for ``j < 2``), so that the
    frame loop can solve two frames at once (:func:`_run_path_frames`):
    two frames back the guess is as good as one back (two safeguarded
    Halley steps on the paper's path either way)."""
    s, cx, cy, tx, ty = cp[:5]
    return s + ((px - cx) * tx + (py - cy) * ty) * tx


def _display_force(push, Dt, Kh, ring_e, k, dh, N, L, R, zeroB):
    """The displayed operator's force at tick ``k`` before tremor and noise:
    push along the displayed tangent, ``-K_h e`` along its normal with ``e``
    the error displayed ``d_h`` ticks earlier (zero before the first)."""
    jh = (k - dh) // N - L
    eh = ring_e[jh % R] if (k >= dh and jh >= 0) else zeroB
    return push * Dt + np.stack([(Kh * eh) * Dt[1], -(Kh * eh) * Dt[0]])


def _solve_hand_velocity(applied, f0, nrm, z0, s, bh):
    """The hand velocity ``y`` of a tick whose operator force depends on it
    (servo delay 0, :mod:`models.operators`): the root of ``g(y) = y -
    n . applied(f0 - (z0 y + s) n)``, ``applied`` the robot's velocity for a
    sensed force (the law, controller elements, velocity lag).  ``g`` is
    increasing when the normal velocity grows with the normal force (the
    law at ``z0 >= 0``): its root lies between 0 and ``h0 = n . applied(f0 -
    s n)``.  Newton steps from the linearised root ``h0 / (1 + z0 bh)``
    (``bh`` the law's normal admittance ``c c_tau``), kept inside that
    bracket by bisection; converged to ``1e-13`` of ``|h0|`` plus the
    applied speed (each member; the normal velocity is rounded at that
    speed's scale).

    Raises RuntimeError when a member does not converge in 60 steps."""
    def h(y):
        fv = applied(f0 - (z0 * y + s) * nrm)
        return fv[0] * nrm[0] + fv[1] * nrm[1]

    v0 = applied(f0 - s * nrm)
    h0 = v0[0] * nrm[0] + v0[1] * nrm[1]
    lo, hi = np.minimum(0.0, h0), np.maximum(0.0, h0)
    y = h0 / (1.0 + z0 * bh)
    # the normal velocity is rounded at the scale of the whole velocity
    tol = 1e-13 * (np.abs(h0) + np.hypot(v0[0], v0[1])) + 1e-300
    skip = ~np.isfinite(h0)  # a member already past overflow: left to the divergence test
    for _ in range(60):
        g = y - h(y)
        done = (np.abs(g) <= tol) | skip
        if done.all():
            return y
        # bracket update: g increasing, g(lo) <= 0 <= g(hi)
        lo = np.where(g < 0, y, lo)
        hi = np.where(g > 0, y, hi)
        dy = 1e-7 * (np.abs(y) + np.abs(h0)) + 1e-300
        slope = 1.0 - (h(y + dy) - h(y)) / dy
        with np.errstate(divide="ignore", invalid="ignore"):
            yn = y - g / slope
        bad = ~np.isfinite(yn) | (yn <= lo) | (yn >= hi)
        yn = np.where(bad, 0.5 * (lo + hi), yn)
        y = np.where(done, y, yn)
    g = y - h(y)
    if not np.all((np.abs(g) <= 1e3 * tol) | skip):
        i = int(np.argmax(np.abs(g) / tol))
        raise RuntimeError(f"the hand velocity of the operator's tick did not converge "
                           f"(member {i}: residual {g[i]:.3g} m/s)")
    return y


def _run_path(geom, robot, sensor, user, human, P, timing, n_ticks, stride,
              bound, rngs, member_rng, bar, ctl=None, op=None):
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    T_ = _c0(T)
    B = P["c"].size
    from .linescalar import _run_line_scalar, line_scalar_applies

    if _SCALAR_LINE and line_scalar_applies(geom, user, human, robot, sensor, B,
                                            ctl, op):
        # one member on the straight path: the same operations on floats
        return _run_line_scalar(geom, robot, sensor, user, human, P, timing,
                                n_ticks, stride, bound, rngs, member_rng, bar, op,
                                ctl)
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    tol = _TOL_FACTOR * getattr(geom, "wavelength", 1.0)
    closest = _closest_solver(geom, tol)
    guessed = not isinstance(geom, LinePath)  # the line's search takes no guess
    from .fast import _FrameTerms

    frame_terms = _FrameTerms(B, kd)
    is_human = user == "human"
    sees_true = is_human and human.sees == "true"
    arm = is_human and (human.has_arm or op is not None)
    need_true = sees_true or arm
    # the per-tick law of need_true: models.simulate.fast._LawBlock (the
    # operations of _velocity_single on preallocated buffers), unless this
    # module's _velocity_single has been replaced (tests/test_arm_amplitude.py
    # renders the normal force another way through it)
    law1 = None
    if need_true and _velocity_single is _fixture._velocity_single:
        from .fast import _LawTick

        law1 = _LawTick(B, c, ct, kd)
    noisy = sensor.noise > 0 or sensor.resolution > 0
    # start on the path, initial error along the left normal; the frame
    # ring: tangent (2, B) and measured signed error (m)
    pos, start_cp, R, ring_t, ring_e, pre_t, zeroB = _start_state(geom, P, B, L, N, dh)
    cam_cp = start_cp
    cam_back = (start_cp, start_cp)  # the closest points of frames j - 2, j - 1
    # human signals
    sig = _HumanSignals(human, F, 2, T, rngs, member_rng) if is_human else None
    if is_human:
        sig.start_push(N * T)  # the push magnitude changes at the frame rate
    if is_human:
        trem = human.tremor > 0
        S, C = sig.trem_x0.copy(), sig.trem_x1.copy()  # tremor x[k], x[k+1]
        ta, tb = sig.tremor_tables(N)
        true_ring_e = np.zeros((dh + 1, B))
        e_hist = None
        # the arm's M, B, K, T^2 and T as 0-d arrays (_c0)
        arm_c = tuple(_c0(v) for v in (human.arm_mass, human.arm_damping,
                                       human.arm_stiffness, T * T, T))
    chunk = N * max(1, 2048 // N)
    noise = None
    cam_noise = None
    # controller elements (models.controller): force filter, virtual mass
    filt = ctl is not None and ctl.filters and is_human
    mass = ctl is not None and ctl.has_mass
    per_tick = filt or mass
    if filt:
        beta_f = ctl.filter_gain(T)
        y_f = None  # filter state, started at the first reading
    if mass:
        m_e1, m_e2 = ctl.mass_factors(T, c, ct)
        v_m = None  # rendered velocity, started at the first command
    # servo delay line (the last d commands) and velocity lag; with one tick
    # a step (need_true or per_tick) a queue of the d (2, B) commands, the
    # oldest first (the same arrays the block form's concatenation moves)
    one_tick = need_true or per_tick
    vhist = np.zeros((2, d, B))
    if one_tick:
        vq = collections.deque(np.zeros((2, B)) for _ in range(d))
    alpha = robot.lag_alpha
    vlag = np.zeros((2, B)) if alpha < 1.0 else None
    active, all_active, diverged, div_time, done, end_time = _batch_status(B)
    prev_s = np.full(B, geom.start)
    end = geom.end
    rec = _Recorder(n_ticks, stride, B, 2, 2, pad=1)
    f = np.zeros((2, B))
    v_frame = None
    f_base = np.zeros((2, B))
    true_cp = start_cp
    Dt = pre_t
    terms = None
    k_stop = n_ticks
    k = 0

    def _applied_now(fx):
        # the velocity applied over this tick for a sensed force fx with no
        # servo delay: filter, law, virtual mass, velocity lag (the state
        # updates below, without committing them)
        fs = fx
        if filt:
            fs = fx.copy() if y_f is None else y_f + beta_f * (fx - y_f)
        v = _velocity_single(fs, Dt, c, ct, kd, terms)
        if mass and v_m is not None:
            v = _mass_step(v_m, v, _dg_unit(fs, Dt, kd, terms), m_e1, m_e2)
        if vlag is not None:
            v = vlag + alpha * (v - vlag)
        return v

    while True:
        if k % chunk == 0 and k < n_ticks:
            K = min(chunk, n_ticks - k)
            k0 = k
            noise, cam_noise = _noise_draws(K, sig, sensor, N, rngs, member_rng)
        frame = k % N == 0
        if frame:
            j = k // N
            mx, my = _camera_reading(sensor, pos, cam_noise, (k - k0) // N)
            cam_cp = closest(mx, my, _guess(cam_back[0], mx, my) if guessed else None)
            cam_back = (cam_back[1], cam_cp)  # frames j - 1, j
            slot = j % R
            ring_t[slot, 0], ring_t[slot, 1] = cam_cp[3], cam_cp[4]
            ring_e[slot] = cam_cp[5]
            # divergence and end point (on the measurement); nothing to do
            # when every member is active, within the bound and before the
            # end (a NaN fails the tests and takes the full path)
            err_abs = np.abs(cam_cp[5])
            s_now = cam_cp[0]
            if not (all_active and _all(err_abs <= bound) and _all(s_now < end)):
                newly_div = active & ~(err_abs <= bound)
                any_div = _any(newly_div)
                if any_div:
                    diverged |= newly_div
                    div_time[newly_div] = k * T
                newly_end = active & ~newly_div & (s_now >= end)
                any_end = _any(newly_end)
                if any_end:
                    end_time[newly_end] = _end_time(s_now, prev_s, end, k, N, T,
                                                    B)[newly_end]
                    done |= newly_end
                if any_div or any_end:
                    active = ~(diverged | done)
                    all_active = _all(active)
            prev_s = s_now
            # fixture inputs: the frame L frames old (eq. 17 and u)
            Dt, ef = _held_frame(j, L, R, ring_t, ring_e, pre_t, zeroB)
            u = _error_input(s_err, ef, Dt, B)
            # _frame_terms(Dt, u, kd) on preallocated buffers (the same
            # operations; the buffers are this frame's until the next)
            terms = frame_terms(Dt, u)
            # the same terms with a tick axis, for blocks of ticks (2, n, B)
            terms_blk = (terms[0][:, None], terms[1][:, None], terms[2],
                         terms[3])
            if is_human:
                push = sig.next_push()
            else:
                f = F * Dt  # perfect user: F along the preferred direction
                v_frame = _velocity_single(f, Dt, c, ct, kd, terms)
        # ---- true error when needed this tick ----------------------------
        recording = k % stride == 0
        if need_true or (recording and (noisy or not frame)):
            true_cp = closest(pos[0], pos[1],
                              _guess(true_cp, pos[0], pos[1]) if guessed else None)
        elif frame:
            true_cp = cam_cp
        if k == n_ticks or (not all_active and not active.any()):
            rec.add(k * T, pos, f, true_cp[5], true_cp[0])
            k_stop = k
            break
        # ---- a block of ticks k .. k + n - 1 (to the next frame) that share
        # D and u: their forces and fixture velocities are evaluated
        # together, with the same elementwise operations as tick by tick
        # (so the same numbers); positions accumulate tick by tick
        n = 1 if (need_true or per_tick) else min(N - k % N, n_ticks - k)
        if is_human:
            if need_true:
                # push along the direction seen now; corrective force -K_h e
                # along the normal seen now, e the error seen d_h ticks before
                # (th and the normal nrm built in place of np.stack: the
                # same arrays)
                th = np.empty((2, B))
                th[0], th[1] = true_cp[3], true_cp[4]
                nrm = np.empty((2, B))
                np.negative(th[1], out=nrm[0])
                nrm[1] = th[0]
                if sees_true:
                    slot = k % (dh + 1)
                    true_ring_e[slot] = true_cp[5]
                    eh = true_ring_e[(k - dh) % (dh + 1)] if k >= dh else zeroB
                    # push th + (K_h e th_y, -K_h e th_x), component by component
                    f_base = push * th
                    ke = Kh * eh
                    f_base[0] += ke * th[1]
                    f_base[1] += (-ke) * th[0]
                elif frame or (k - dh) % N == 0:
                    f_base = _display_force(push, Dt, Kh, ring_e, k, dh, N, L,
                                            R, zeroB)
                f = f_base
                if trem:
                    f = f + S
                    S, C = C, sig.trem_c2 * C - S
                if noise is not None:
                    f = f + noise[k - k0]
                if op is not None:  # models.operators: f_op = -(z0 y + s) n
                    e_now = true_cp[5]
                    z0, s_op = op.free(k, e_now)
                    if z0 is None:  # the arm of the error before the tick
                        f = f - s_op * nrm
                    else:
                        if d:  # y[k]: the command d ticks old, through the lag
                            va0 = vq[0]
                            if vlag is not None:
                                va0 = vlag + alpha * (va0 - vlag)
                            y_op = va0[0] * nrm[0] + va0[1] * nrm[1]
                            if not all_active:  # a stopped member does not move
                                y_op = np.where(active, y_op, 0.0)
                        else:
                            y_op = _solve_hand_velocity(
                                lambda fx: _applied_now(fx), f, nrm, z0, s_op,
                                c * ct)
                        f = f - (z0 * y_op + s_op) * nrm
                elif arm:
                    e_now = true_cp[5]
                    if e_hist is None:
                        e_hist = (e_now.copy(), e_now.copy())
                    e1, e2 = e_hist
                    # fa = -(M (e - 2 e1 + e2) / T^2 + B (e - e1) / T + K e),
                    # the same operations in the same order (2 e1 = e1 + e1
                    # exactly; the constants as 0-d arrays, _c0)
                    fa = e_now - (e1 + e1)
                    fa += e2
                    np.multiply(arm_c[0], fa, fa)
                    fa /= arm_c[3]
                    fb_ = e_now - e1
                    np.multiply(arm_c[1], fb_, fb_)
                    fb_ /= arm_c[4]
                    fa += fb_
                    fa += np.multiply(arm_c[2], e_now)
                    np.negative(fa, fa)
                    e_hist = (e_now.copy(), e1)
                    f = f + fa * nrm
                fblk = f[:, None]
                # eq. (8) on preallocated buffers, the operations of
                # _velocity_single (models.simulate.fast._LawTick, the
                # frame loop's _LawBlock for one tick)
                if law1 is not None:
                    vblk = law1(f, terms)[:, None]
                else:
                    vblk = _velocity_single(f, Dt, c, ct, kd, terms)[:, None]
            else:
                # the displayed operator: push along the displayed direction,
                # corrective force -K_h e along its normal, e the error
                # displayed d_h ticks earlier (it changes within the block
                # where (k - d_h) is a multiple of N)
                fblk = np.empty((2, n, B))
                if trem:  # the block's tremor from the state (x[k], x[k+1])
                    tblk = ta[:n] * C[:, None] - tb[:n] * S[:, None]
                    S, C = ta[n] * C - tb[n] * S, ta[n + 1] * C - tb[n + 1] * S
                i = 0
                while i < n:
                    kk = k + i
                    if i == 0 or (kk - dh) % N == 0:
                        f_base = _display_force(push, Dt, Kh, ring_e, kk, dh,
                                                N, L, R, zeroB)
                    i_end = min(n, i + ((dh - kk - 1) % N) + 1)
                    if trem:
                        np.add(f_base[:, None], tblk[:, i:i_end],
                               out=fblk[:, i:i_end])
                    else:
                        fblk[:, i:i_end] = f_base[:, None]
                    i = i_end
                if noise is not None:
                    fblk += noise[k - k0:k - k0 + n].transpose(1, 0, 2)
                vblk = _velocity_single(fblk, Dt[:, None], c, ct, kd, terms_blk)
        else:
            fblk = np.broadcast_to(f[:, None], (2, n, B))
            vblk = np.broadcast_to(v_frame[:, None], (2, n, B))
        if per_tick:  # n == 1: the sensed force and the law, tick by tick
            fs = fblk[:, 0]
            if filt:
                y_f = fs.copy() if y_f is None else y_f + beta_f * (fs - y_f)
                fs = y_f
                vblk = _velocity_single(fs, Dt, c, ct, kd, terms)[:, None]
            if mass:
                vs = vblk[:, 0]
                if v_m is None:
                    v_m = vs.copy()
                else:
                    v_m = _mass_step(v_m, vs, _dg_unit(fs, Dt, kd, terms),
                                     m_e1, m_e2)
                vblk = v_m[:, None]
        if one_tick:  # n == 1: the block form below for one tick
            v1 = vblk[:, 0]
            if d:  # the command d ticks old
                va1 = vq.popleft()
                vq.append(v1)
            else:
                va1 = v1
            if vlag is not None:
                vlag += alpha * (va1 - vlag)
                va1 = vlag.copy()
            if not all_active:
                va1 = va1 * active
            if op is not None and is_human:  # the hand velocity of this tick
                op.commit(k, va1[0] * nrm[0] + va1[1] * nrm[1], e_now)
            if recording:
                rec.add(k * T, pos, fblk[:, 0], true_cp[5], true_cp[0])
            pos = pos + np.multiply(T_, va1)  # = add.reduce of (pos, T va) over axis 0
            f = fblk[:, 0]
            if bar is not None:
                bar.update(1)
            k += 1
            continue
        # servo delay: the applied velocities are the commands d ticks old
        va, vhist = _servo_delayed(vhist, vblk, n, d)
        if vlag is not None:  # first-order velocity loop, tick by tick
            va = va.copy()
            for i in range(n):
                vlag += alpha * (va[:, i] - vlag)
                va[:, i] = vlag
        if not all_active:
            va = va * active
        if op is not None and is_human:  # the hand velocity of this tick
            op.commit(k, va[0, 0] * nrm[0] + va[1, 0] * nrm[1], e_now)
        # positions at the ticks of the block, accumulated in order
        acc = np.empty((n + 1, 2, B))
        acc[0] = pos
        np.multiply(T, va.transpose(1, 0, 2), out=acc[1:])
        if recording:
            rec.add(k * T, pos, fblk[:, 0], true_cp[5], true_cp[0])
        inner = [i for i in range(1, n) if (k + i) % stride == 0]
        if inner:
            for i in range(n):
                np.add(acc[i], acc[i + 1], out=acc[i + 1])
            for i in inner:
                p = acc[i]
                true_cp = closest(p[0], p[1], _guess(true_cp, p[0], p[1]))
                rec.add((k + i) * T, p, fblk[:, i], true_cp[5], true_cp[0])
            pos = acc[n].copy()
        else:  # reduce along axis 0 adds in order: the same sums
            pos = np.add.reduce(acc, axis=0)
        f = fblk[:, n - 1]
        if bar is not None:
            bar.update(n)
        k += n
    return _path_result(rec, diverged, div_time, end_time, done, k_stop, T)
