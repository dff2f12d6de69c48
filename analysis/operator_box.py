r"""A robust set of an arm box against operators from the box: :func:`validate_box`.

The campaign is described in :mod:`analysis.operator_validation`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .operator_result import _AXES, _T, OperatorValidation, _canonical_run


#: The arm box of the README's example (kg, N s/m, N/m).
DEFAULT_BOX = dict(arm_mass=(0.5, 1.5), arm_damping=(2.0, 50.0),
                   arm_stiffness=(100.0, 1000.0))


def box_schedules(box, n_ticks, rng, n_each=4, dwell=(0.05, 0.5), drift_period=(2.0, 10.0),
                  jump_ticks=(1, 30), servo_period=_T):
    """Time-varying operators within an arm box.

    Parameters
    ----------
    box : dict
        ``arm_mass``, ``arm_damping``, ``arm_stiffness`` as ``(lo, hi)``.
    n_ticks : int
    rng : numpy.random.Generator
    n_each : int
        Operators of each kind.
    dwell : (float, float)
        Switching: dwell time range between random box points (s).
    drift_period : (float, float)
        Drift: period range of each parameter's sinusoid across the box (s).
    jump_ticks : (int, int)
        Jumps: dwell range at a vertex (ticks).
    servo_period : float

    Returns
    -------
    dict
        ``{"switching": (n_ticks, n_each) arrays per axis, "drift": ...,
        "jumps": ...}``: ``{kind: {axis: ndarray}}``.
    """
    lo = np.array([box[a][0] for a in _AXES])
    hi = np.array([box[a][1] for a in _AXES])
    out = {}
    t = np.arange(n_ticks) * servo_period
    for kind in ("switching", "drift", "jumps"):
        cols = np.empty((3, n_ticks, n_each))
        for j in range(n_each):
            if kind == "drift":
                per = rng.uniform(*drift_period, size=3)
                ph = rng.uniform(0, 2 * np.pi, size=3)
                w = 0.5 * (1 + np.sin(2 * np.pi * t[None] / per[:, None] + ph[:, None]))
                cols[:, :, j] = lo[:, None] + (hi - lo)[:, None] * w
                continue
            k = 0
            while k < n_ticks:
                if kind == "switching":
                    n = max(1, int(round(rng.uniform(*dwell) / servo_period)))
                    val = lo + (hi - lo) * rng.random(3)
                else:
                    n = int(rng.integers(jump_ticks[0], jump_ticks[1] + 1))
                    val = np.where(rng.random(3) < 0.5, lo, hi)
                cols[:, k:k + n, j] = val[:, None]
                k += n
        out[kind] = {a: cols[i] for i, a in enumerate(_AXES)}
    return out


def worst_switching(vertices, dwell=(1, 2, 5, 12, 30, 60)):
    """The periodic switching between two vertices that grows fastest.

    Over every pair of vertex matrices ``A_i, A_j`` and dwell times
    ``n_i, n_j`` (samples: ticks, or frames of a lifted loop), the growth
    per sample ``rho(A_j^{n_j} A_i^{n_i})^{1/(n_i + n_j)}``: a lower bound
    on the joint spectral radius
    of the vertex set (a switching law that grows shows the frozen-operator
    certificate does not extend to time variation; none growing proves
    nothing).

    Returns
    -------
    (float, tuple)
        The growth per sample and ``(i, n_i, j, n_j)``.
    """
    V = [np.asarray(a, dtype=float) for a in vertices]
    nmax = max(dwell)
    pw = []
    for A in V:
        P = [np.eye(A.shape[0])]
        for _ in range(nmax):
            P.append(A @ P[-1])
        pw.append(P)
    best = (0.0, None)
    for i in range(len(V)):
        for j in range(i + 1, len(V)):
            for ni in dwell:
                for nj in dwell:
                    r = float(np.max(np.abs(np.linalg.eigvals(pw[j][nj] @ pw[i][ni])))) \
                        ** (1.0 / (ni + nj))
                    if r > best[0]:
                        best = (r, (i, ni, j, nj))
    return best


def validate_box(box=None, *, design=None, margin=0.02, n_random=8, n_each=4,
                 duration=6.0, e0=1e-6, seed=0, decay=1.0):
    """Operators from an arm box, constant and time-varying, in the simulator.

    Parameters
    ----------
    box : dict, optional
        Arm ranges (default :data:`DEFAULT_BOX`).
    design : dict, optional
        Model keywords (default: the paper's path/human design with the
        camera read every tick, ``sensor_period = sensor_latency = T``,
        where the robust set is certified).
    margin : float
        ``k_d`` inside is the set's upper end minus ``margin``, outside plus
        ``margin``.
    n_random, n_each : int
        Random constant interior operators; time-varying operators of each
        kind (:func:`box_schedules`).
    duration : float
        Run time (s).
    e0 : float
        Initial error (m); inside the law's basin for the box's masses.
    seed : int
    decay : float
        A run inside "decays" when its late/early and late/initial ratios
        are below this (default 1: smaller at the end than at the start;
        the linear radii beside say how fast).

    Returns
    -------
    OperatorValidation
    """
    from models.operators import ArmSchedule
    from models.params import paper_design

    from .stability import stable_kd_intervals

    t0 = time.perf_counter()
    box = dict(DEFAULT_BOX if box is None else box)
    dsg = paper_design("path", "human")
    dsg.update(sensor_period=_T, sensor_latency=_T)
    dsg.pop("k_d")
    if design:
        dsg.update(design)
    s = stable_kd_intervals("path", "human", **dsg, **box)
    if not s.intervals:
        raise ValueError(f"the box {box} has no stable k_d at this design")
    hi = s.intervals[0][1]
    worst = next((w for w in s.worst if w["end"] == "hi"), None)
    k_in, k_out = hi - margin, hi + margin
    rng = np.random.default_rng(seed)
    T = float(dsg["servo_period"])
    n_ticks = int(math.ceil(duration / T - 1e-9))
    verts = [tuple(box[a][(i >> j) & 1] for j, a in enumerate(_AXES)) for i in range(8)]
    interior = [tuple(float(rng.uniform(*box[a])) for a in _AXES) for _ in range(n_random)]
    const = np.array(verts + interior)  # (M, 3)
    sched = box_schedules(box, n_ticks + 1, rng, n_each=n_each, servo_period=T)
    # the fastest-growing periodic switching between two vertices (linear
    # tick model), run in the simulator as one more time-varying operator
    import symbolic

    def plant(kd, m, b, k):
        return np.asarray(symbolic.plant_arrays("path", "human", k_d=kd, arm_mass=m,
                                                arm_damping=b, arm_stiffness=k, **dsg).A)
    # (lifted loop: the matrices are per camera frame of N ticks, the
    # switching at frame starts)
    N = int(round(float(dsg["sensor_period"]) / T))
    sw_rate, (vi, ni, vj, nj) = worst_switching([plant(k_in, *v) for v in verts])
    sw_rate = sw_rate ** (1.0 / N)
    pattern = np.repeat(np.array([vi] * ni + [vj] * nj), N)
    idx = np.resize(pattern, n_ticks + 1)
    sched["worst switching"] = {a: np.array([verts[w][i] for w in idx])[:, None]
                                for i, a in enumerate(_AXES)}
    cols = [const[None, :, i] for i in range(3)]
    kinds = {"vertex": len(verts), "interior": len(interior)}
    for kind, ax in sched.items():
        for i, a in enumerate(_AXES):
            cols[i] = np.concatenate([np.broadcast_to(cols[i], (n_ticks + 1, cols[i].shape[1])),
                                      ax[a]], axis=1)
        kinds[kind] = ax[_AXES[0]].shape[1]
    op = ArmSchedule(*cols)
    ratio, growth, ticks = _canonical_run(dsg, k_in, op, e0, duration, 1)
    groups, i = {}, 0
    for kind, n in kinds.items():
        groups[kind] = dict(late_early=float(np.max(ratio[i:i + n])),
                            late_initial=float(np.max(growth[i:i + n])))
        i += n
    # outside: the worst operator of the result, and every constant one
    wop = {a: float(worst["operator"][a]) for a in _AXES} if worst else dict(
        zip(_AXES, verts[0]))
    w_arm = ArmSchedule(*[np.array([wop[a]]) for a in _AXES])
    r_out, g_out, _ = _canonical_run(dsg, k_out, w_arm, e0, duration, 1)
    # every constant operator outside too (how many of them the k_d outside
    # destabilises)
    _, g_const, _ = _canonical_run(dsg, k_out, ArmSchedule(*[const[None, :, i] for i in
                                                            range(3)]), e0, duration, 1)
    # the same constant arms with the servo timing (not what the set
    # certifies): how many of them do not decay at k_in
    _, g_servo, _ = _canonical_run(dsg, k_in, ArmSchedule(*[const[None, :, i] for i in
                                                            range(3)], timing="servo"),
                                   e0, duration, 1)
    # linear radii of the constant operators (symbolic.plant_arrays) at k_in
    # and of the worst at k_out
    def rho(kd, m, b, k):
        return float(np.max(np.abs(np.linalg.eigvals(plant(kd, m, b, k)))))
    rho_in = max(rho(k_in, *op3) for op3 in const) ** (1.0 / N)
    rho_out = rho(k_out, *(wop[a] for a in _AXES)) ** (1.0 / N)
    def ok(g):
        return g["late_initial"] < decay and g["late_early"] < decay
    const_ok = ok(groups["vertex"]) and ok(groups["interior"])
    tv_ok = all(ok(groups[k]) for k in sched)
    notes = [f"initial error {e0:g} m, duration {duration:g} s, arm timing 'tick' "
             f"(the linear model's); linear radii per servo tick"]
    if not s.certified:
        notes.append("the robust set is NOT certified (sampled operators): the campaign "
                     "tests a necessary condition")
    if np.any(g_servo >= decay):
        notes.append(f"{int(np.sum(g_servo >= decay))} of {g_servo.size} constant arms do not "
                     f"decay at k_d {k_in:.6g} with the servo timing (on the current tick's "
                     f"motion), which the set does not cover (DERIVATION.md section 7)")
    if not tv_ok:
        notes.append("a time-varying operator within the box does not decay: the "
                     "certificate covers frozen (LTI) operators only")
    return OperatorValidation(
        kind="box", design=dict(dsg, **{a: list(box[a]) for a in _AXES}),
        certificate=dict(intervals=[list(p) for p in s.intervals], method=s.method,
                         certified=bool(s.certified), worst=list(s.worst)),
        k_d_inside=k_in, k_d_outside=k_out, operators=kinds, ticks=ticks,
        ratio_inside=groups, ratio_outside=dict(late_early=float(r_out[0]),
                                                late_initial=float(g_out[0])),
        worst_operator=wop,
        linear=dict(max_radius_inside_constant=rho_in, radius_outside_worst=rho_out,
                    worst_switching_growth_per_tick=sw_rate,
                    worst_switching=dict(first=dict(zip(_AXES, verts[vi])),
                                         ticks_first=ni * N,
                                         second=dict(zip(_AXES, verts[vj])),
                                         ticks_second=nj * N),
                    constant_growing_outside=int(np.sum(g_const > 1.0)),
                    servo_timing_growing_inside=int(np.sum(g_servo >= decay)),
                    constant_outside=int(g_const.size)),
        stable_inside=bool(const_ok and tv_ok), unstable_outside=bool(g_out[0] > 1.0),
        decay=decay, seconds=time.perf_counter() - t0, notes=notes)
