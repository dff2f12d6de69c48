"""The straight path's frame loop for the canonical operator, who sees the
true error (:meth:`models.users.HumanModel.canonical`): one camera frame of
``N`` ticks per pass, bitwise the generic tick loop
:func:`models.simulate.core._run_path` (see ``models.simulate.run._FAST_LINE``).

The generic loop takes the canonical operator one tick at a time, because
the operator's force at tick ``k`` uses the true error of tick ``k - d_h``.
On a straight line the true closest point is the tool's own coordinates
(``s = x``, ``e = y``, tangent ``(1, 0)``), and when the human delay is at
least a frame (``d_h >= N``; the paper's operators have 30-75 ticks against
10) every force of a frame is known when the frame starts.  The frame's
forces, the law (eqs. 8 and 11) and the positions are then evaluated for
its ``N`` ticks together, with the generic loop's elementwise operations in
its order (the law through :func:`models.fixture._velocity_single` on the
frame's block; positions summed tick after tick), so the numbers are the
generic loop's, bit for bit; tests/test_line_loop.py compares the two.
"""

from __future__ import annotations

import numpy as np

from ..fixture import _frame_terms, _velocity_single
from ..tasks import LinePath
from ..users import _HumanSignals
from .core import (_batch_status, _end_time, _error_input, _held_frame, _path_closest,
                   _path_result, _servo_delayed, _start_state)
from .results import _Recorder

__all__ = []


def line_loop_applies(geom, user, human, robot, sensor, stride, timing, ctl, op):
    """True when :func:`_run_line_true` computes the run (module docstring):
    a straight path, the canonical operator with a human delay of at least
    a frame, no velocity lag, controller dynamics, operator impedance or
    camera noise, records at frame ticks."""
    N, dh = timing["N"], timing["dh"]
    return (isinstance(geom, LinePath) and user == "human" and human.is_canonical
            and op is None and not (ctl is not None and (ctl.filters or ctl.has_mass))
            and robot.lag_alpha == 1.0 and sensor.noise == 0
            and sensor.resolution == 0 and stride % N == 0 and dh >= N)


def _run_line_true(geom, robot, sensor, user, human, P, timing, n_ticks, stride,
                   bound, rngs, member_rng, bar):
    """Arguments and result as :func:`models.simulate.core._run_path`."""
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    B = P["c"].size
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    pos, _start_cp, R, ring_t, ring_e, pre_t, zeroB = _start_state(geom, P, B, L, N, dh)
    sig = _HumanSignals(human, F, 2, T, rngs, member_rng)
    sig.start_push(N * T)
    # true errors (y) of the last M ticks, tick j in slot j % M
    M = dh + N + 1
    ymem = np.zeros((M, B))
    vhist = np.zeros((2, d, B))
    active, all_active, diverged, div_time, done, end_time = _batch_status(B)
    prev_s = np.full(B, geom.start)
    end = geom.end
    rec = _Recorder(n_ticks, stride, B, 2, 2, pad=1)
    f = np.zeros((2, B))
    k_stop = n_ticks
    k = 0
    while True:
        if k % N:
            # the last tick, between frames (n_ticks not a multiple of N): no
            # camera frame there; the generic loop records the true point
            rec.add(k * T, pos, f, pos[1].copy(), pos[0].copy())
            k_stop = k
            break
        # ---- camera frame j at tick k (every other pass starts at a frame)
        j = k // N
        cam_cp = _path_closest(geom, pos[0], pos[1], None, 0.0)
        slot = j % R
        ring_t[slot, 0], ring_t[slot, 1] = cam_cp[3], cam_cp[4]
        ring_e[slot] = cam_cp[5]
        err_abs = np.abs(cam_cp[5])
        newly_div = active & ~(err_abs <= bound)
        if newly_div.any():
            diverged |= newly_div
            div_time[newly_div] = k * T
        s_now = cam_cp[0]
        newly_end = active & ~newly_div & (s_now >= end)
        if newly_end.any():
            end_time[newly_end] = _end_time(s_now, prev_s, end, k, N, T, B)[newly_end]
            done |= newly_end
        prev_s = s_now
        if newly_div.any() or newly_end.any():
            active = ~(diverged | done)
            all_active = bool(active.all())
        Dt, ef = _held_frame(j, L, R, ring_t, ring_e, pre_t, zeroB)
        u = _error_input(s_err, ef, Dt, B)
        terms = _frame_terms(Dt, u, kd)
        terms_blk = (terms[0][:, None], terms[1][:, None], terms[2], terms[3])
        push = sig.next_push()
        # the true closest point of tick k: the camera's (no noise)
        ymem[k % M] = cam_cp[5]
        if k == n_ticks or not active.any():
            rec.add(k * T, pos, f, cam_cp[5], cam_cp[0])
            k_stop = k
            break
        n = min(N, n_ticks - k)
        # ---- the frame's ticks k .. k + n - 1 ------------------------------
        # the operator: push along the true tangent (1, 0), -K_h e along its
        # normal (0, -1)... as the generic loop: push th + ((K_h e) th_y,
        # -(K_h e) th_x), e the true error d_h ticks earlier (0 before)
        ticks = k + np.arange(n) - dh
        eh = np.where((ticks >= 0)[:, None], ymem[ticks % M], 0.0)   # (n, B)
        th0 = np.ones((n, B))
        th1 = np.zeros((n, B))
        keh = Kh * eh
        fblk = np.empty((2, n, B))
        np.add(push * th0, keh * th1, out=fblk[0])
        np.add(push * th1, (-keh) * th0, out=fblk[1])
        vblk = _velocity_single(fblk, Dt[:, None], c, ct, kd, terms_blk)
        if k % stride == 0:
            rec.add(k * T, pos, fblk[:, 0], cam_cp[5], cam_cp[0])
        va, vhist = _servo_delayed(vhist, vblk, n, d)
        if not all_active:
            va = va * active
        acc = np.empty((n + 1, 2, B))
        acc[0] = pos
        np.multiply(T, va.transpose(1, 0, 2), out=acc[1:])
        for i in range(n):
            np.add(acc[i], acc[i + 1], out=acc[i + 1])
        # the true errors of the frame's inner ticks (tick k + n is the next
        # frame's)
        for i in range(1, n):
            ymem[(k + i) % M] = acc[i, 1]
        pos = acc[n].copy()
        f = fblk[:, n - 1]
        if bar is not None:
            bar.update(n)
        k += n
    return _path_result(rec, diverged, div_time, end_time, done, k_stop, T)
