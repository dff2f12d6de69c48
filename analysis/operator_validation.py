r"""Certified designs against operators of their class in the nonlinear
simulator (issue 13, "Validate both").

Two campaigns, each on the canonical straight path (``models.simulate``,
``canonical=True``: the operator sees the true error, no tremor or noise),
from a small initial error (the certificates are local: with an arm the
law's basin is about 1e-4 m at 1 kg, ``analysis.stability.ARM_CAVEAT``):

:func:`validate_box`
    The robust set of an arm box (:func:`analysis.stable_kd_intervals` with
    ranges; certified by the Edge Theorem for the tick-rate loop) at a
    ``k_d`` inside its upper end, against operators drawn from the box:
    every vertex, random interior points, and operators that vary in time
    within the box (:class:`models.operators.ArmSchedule`): piecewise
    constant switching between random points, slow sinusoidal drift, and
    random jumps between vertices every few ticks, and the periodic
    switching between two vertices that grows fastest in the linear tick
    model (:func:`worst_switching`, a lower bound on the joint spectral
    radius; 28 pairs x 36 dwell patterns of 1-60 ticks).  The arm has the
    paper-compatible timing (``timing="tick"``), the one the linear model
    and the certificate cover.  Outside the set (``k_d`` above its upper
    end) the worst operator of the result (``.worst``) is run.  The
    certificate covers each *frozen* operator (LTI); a time-varying one is
    not covered by it, and what the runs show is reported as measured.

:func:`validate_passive`
    A design certified by :func:`analysis.passivity` (the hand port
    positive real: coupled-stable with every LTI positive-real operator at
    the servo rate) against random positive-real impedances
    (:class:`models.operators.Impedance`: backward-Euler sums of 1-3
    mass/spring/damper/Maxwell/inerter branches, and Cayley transforms
    ``R (1 + G)/(1 - G)`` of random bounded-real ``G`` of order 1-3,
    biproper), acting on the current tick's motion (servo timing; with no
    servo delay the simulator solves for each tick's hand velocity).
    Outside (``k_d`` just above ``kd_max``) the worst operator found by a
    search over mass-damper and spring-damper impedances (largest spectral
    radius of the linear port closed with it) is run.  Each random
    operator's linear closed loop (port and operator) is computed too.

The measure of a run is the ratio of the largest ``|e|`` over its last
fifth to that over its first fifth (``late/early``; below 1 decays, above
1 grows; a member that diverges counts as ``inf``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["OperatorValidation", "validate_box", "validate_passive", "box_schedules",
           "random_passive_impedances", "coupled_radius", "worst_passive_operator",
           "worst_switching", "servo_operator_plant",
           "late_early_ratio", "DEFAULT_BOX", "PASSIVE_DESIGNS"]

_T = 1 / 300

#: The arm box of the README's example (kg, N s/m, N/m).
DEFAULT_BOX = dict(arm_mass=(0.5, 1.5), arm_damping=(2.0, 50.0),
                   arm_stiffness=(100.0, 1000.0))

#: Designs with a positive-real hand port (servo delay 0), with a ``k_d``
#: below their ``kd_max``: the tick port (camera every tick, no latency;
#: kd_max 0.8273 = g/(1+g) at a T = 2), the tick port with one tick of
#: latency (kd_max 0.6150) and the paper's camera (10 ticks, one frame of
#: latency; kd_max 0.1377), the latter also with a 10 Hz force filter; and
#: the damped-port class: the tick port with latency at k_d 0.65 (not
#: positive real: damping margin 135.6 N s/m) for operators with at least
#: 145 N s/m of damping (``operator_damping``; kd_max 0.6516 there).
PASSIVE_DESIGNS = {
    "tick": dict(k_d=0.8, servo_delay=0.0, sensor_period=_T, sensor_latency=0.0),
    "tick-latency": dict(k_d=0.6, servo_delay=0.0, sensor_period=_T,
                         sensor_latency=_T),
    "camera": dict(k_d=0.13, servo_delay=0.0, sensor_period=10 * _T,
                   sensor_latency=10 * _T),
    "camera-filter": dict(k_d=0.13, servo_delay=0.0, sensor_period=10 * _T,
                          sensor_latency=10 * _T, force_filter_hz=10.0),
    "tick-latency-damped": dict(k_d=0.65, servo_delay=0.0, sensor_period=_T,
                                sensor_latency=_T, operator_damping=145.0),
}


def late_early_ratio(errors):
    """``max |e|`` over the last fifth over ``max |e|`` over the first fifth.

    Parameters
    ----------
    errors : ndarray, shape (n_records, B)

    Returns
    -------
    ndarray, shape (B,)
        ``inf`` where the run is not finite.
    """
    e = np.abs(np.asarray(errors, dtype=float))
    n = e.shape[0]
    q = max(1, n // 5)
    early = np.nanmax(e[:q], axis=0)
    late = np.nanmax(e[-q:], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = late / early
    return np.where(np.isfinite(r), r, np.inf)


@dataclass(frozen=True)
class OperatorValidation:
    """One campaign's numbers (see the module docstring).

    Attributes
    ----------
    kind : {"box", "passive"}
    design : dict
        The model keywords (``k_d`` aside).
    certificate : dict
        What certifies the design: the robust set (intervals, method,
        certified, worst) or the passivity result (passive, kd_max,
        criterion).
    k_d_inside, k_d_outside : float
    operators : dict
        Counts per class run inside.
    ticks : int
        Servo ticks of each run.
    ratio_inside : dict
        Per operator class inside, the largest ``late_early`` ratio and the
        largest ``late_initial`` (``max |e|`` over the last fifth over
        ``|e0|``).
    ratio_outside : dict
        The same two figures of the worst operator outside.
    worst_operator : dict
        The operator run outside.
    linear : dict
        Linear figures (spectral radii) beside the runs.
    stable_inside, unstable_outside : bool
        Every run inside decays (``late_initial`` below ``decay``); the
        worst operator outside does not (``late_initial`` above 1: a growth
        the law's saturation may turn into a limit cycle, so ``late_early``
        can be near 1 there).
    decay : float
        The ratio threshold of "decays".
    seconds : float
        Wall time of the campaign.
    notes : list of str
    """

    kind: str
    design: dict
    certificate: dict
    k_d_inside: float
    k_d_outside: float
    operators: dict
    ticks: int
    ratio_inside: dict
    ratio_outside: float
    worst_operator: dict
    linear: dict
    stable_inside: bool
    unstable_outside: bool
    decay: float
    seconds: float
    notes: list = field(default_factory=list)

    def to_dict(self):
        """JSON-ready dict (inf as the string "inf")."""
        def clean(x):
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            if isinstance(x, (np.floating, float)):
                x = float(x)
                return x if math.isfinite(x) else str(x)
            if isinstance(x, np.integer):
                return int(x)
            if isinstance(x, np.bool_):
                return bool(x)
            return x
        return clean({k: getattr(self, k) for k in (
            "kind", "design", "certificate", "k_d_inside", "k_d_outside", "operators",
            "ticks", "ratio_inside", "ratio_outside", "worst_operator", "linear",
            "stable_inside", "unstable_outside", "decay", "seconds", "notes")})

    def describe(self):
        """Text summary."""
        lines = [f"{self.kind} campaign: k_d {self.k_d_inside:.6g} inside, "
                 f"{self.k_d_outside:.6g} outside; {sum(self.operators.values())} "
                 f"operators x {self.ticks} ticks"]
        for k, v in self.ratio_inside.items():
            lines.append(f"  inside  {k:<14} n = {self.operators.get(k, 0):4d}  "
                         f"largest late/early {v['late_early']:.3g}, late/initial "
                         f"{v['late_initial']:.3g}")
        lines.append(f"  outside worst operator {self.worst_operator}: late/early "
                     f"{self.ratio_outside['late_early']:.3g}, late/initial "
                     f"{self.ratio_outside['late_initial']:.3g}")
        lines.append("  linear: " + ", ".join(f"{k} {v:.6g}" if isinstance(v, float)
                                              else f"{k} {v}"
                                              for k, v in self.linear.items()))
        verdict = ("every operator inside decays" if self.stable_inside else
                   "NOT every operator inside decays")
        verdict += ("; the worst outside grows" if self.unstable_outside else
                    "; the worst outside does NOT grow")
        lines.append("  " + verdict)
        lines += ["  note: " + n for n in self.notes]
        return "\n".join(lines)


# --------------------------------------------------------------------------
# box campaign
# --------------------------------------------------------------------------
_AXES = ("arm_mass", "arm_damping", "arm_stiffness")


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


def _canonical_run(design, k_d, operator, e0, duration, stride):
    from models.simulate import simulate
    from models.users import HumanModel

    kw = {k: v for k, v in design.items() if k not in _AXES}
    r = simulate("path", "human", canonical=True, human=HumanModel.canonical(),
                 operator=operator, k_d=k_d, initial_error=e0, duration=duration,
                 record_stride=stride, divergence_bound=1.0, progress=False, **kw)
    e = np.asarray(r.errors).reshape(r.errors.shape[0], -1)
    div = np.asarray(r.diverged).reshape(-1)
    ratio = np.where(div, np.inf, late_early_ratio(e))
    q = max(1, e.shape[0] // 5)
    growth = np.where(div, np.inf, np.nanmax(np.abs(e[-q:]), axis=0) / abs(e0))
    return ratio, growth, int(r.options["n_ticks"])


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


# --------------------------------------------------------------------------
# passive campaign
# --------------------------------------------------------------------------
def random_passive_impedances(rng, n, servo_period=_T):
    """``n`` random positive-real impedances, half branch sums, half Cayley.

    Branch sums: 1-3 distinct kinds of :data:`models.operators.BRANCH_KINDS`
    with log-uniform values (mass 0.01-30 kg, damping 0.1-1000 N s/m,
    stiffness 1-1e5 N/m).  Cayley: ``G`` of order 1-3 with poles of radius
    at most 0.95 (real or a complex pair), scaled to ``max |G| = 0.95`` on
    4096 frequencies, ``R`` 1-3000 N s/m.

    Returns
    -------
    (Impedance, list of str)
        The stacked operators and a label per operator.
    """
    from models.operators import Impedance

    ops, labels = [], []
    kinds = ("mass", "damper", "spring", "maxwell", "inerter")
    for i in range(n):
        if i % 2 == 0:
            br = []
            for kind in rng.choice(kinds, size=int(rng.integers(1, 4)), replace=False):
                m, b, k = (10 ** rng.uniform(-2, 1.5), 10 ** rng.uniform(-1, 3),
                           10 ** rng.uniform(0, 5))
                br.append((str(kind), {"mass": m, "damper": b, "spring": k,
                                       "maxwell": (k, b), "inerter": (m, b)}[kind]))
            ops.append(Impedance.from_branches(br, servo_period))
            labels.append("branches:" + "+".join(k for k, _ in br))
        else:
            order = int(rng.integers(1, 4))
            a = _random_stable(rng, order)
            b = rng.standard_normal(order)
            c = rng.standard_normal(order)
            d = rng.uniform(-1, 1)
            th = np.pi * (np.arange(4096) + 0.5) / 4096
            G = d + np.array([c @ np.linalg.solve(np.exp(1j * t) * np.eye(order) - a, b)
                              for t in th])
            sc = 0.95 / max(np.max(np.abs(G)), abs(d))
            ops.append(Impedance.cayley(a, b * sc, c, d * sc, 10 ** rng.uniform(0, 3.5),
                                        servo_period))
            labels.append(f"cayley:{order}")
    return Impedance.stack(ops), labels


def _random_stable(rng, n):
    """A real ``(n, n)`` matrix with eigenvalues of modulus <= 0.95."""
    lam = []
    while len(lam) < n:
        if n - len(lam) >= 2 and rng.random() < 0.5:
            r, t = 0.95 * rng.random(), rng.uniform(0, np.pi)
            lam.append(np.array([[r * np.cos(t), -r * np.sin(t)],
                                 [r * np.sin(t), r * np.cos(t)]]))
            lam.append(None)
        else:
            lam.append(np.array([[rng.uniform(-0.95, 0.95)]]))
    blocks = [b for b in lam if b is not None]
    A = np.zeros((n, n))
    i = 0
    for b in blocks:
        j = i + b.shape[0]
        A[i:j, i:j] = b
        i = j
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ A @ Q.T


def _lift(a, b, c, d, N):
    """The tick-rate SISO system lifted over ``N`` ticks."""
    n = a.shape[0]
    A = np.linalg.matrix_power(a, N)
    B = np.zeros((n, N))
    Cm = np.zeros((N, n))
    D = np.zeros((N, N))
    for i in range(N):
        B[:, i] = np.linalg.matrix_power(a, N - 1 - i) @ b
        Cm[i] = c @ np.linalg.matrix_power(a, i)
        D[i, i] = d
        for j in range(i):
            D[i, j] = c @ np.linalg.matrix_power(a, i - j - 1) @ b
    return A, B, Cm, D


def coupled_radius(port, imp, index=0):
    """Spectral radius of the hand port closed with ``f = -Z(q) y``.

    The spring term ``K (e + T y)`` is an integrator on ``y`` here; its
    structural eigenvalue at 1 (the conserved difference of the port's
    position and the integrator's) is left out.

    Parameters
    ----------
    port : analysis.passivity.HandPort
    imp : models.operators.Impedance
    index : int
        The operator (member) of ``imp``.

    Returns
    -------
    float
    """
    n = imp.order
    K = float(imp.K[index])
    T = imp.servo_period
    a = np.zeros((n + 1, n + 1))
    a[:n, :n] = imp.A[index]
    a[n, n] = 1.0
    b = np.concatenate([imp.B[index], [T]])
    c = np.concatenate([imp.C[index], [K]])
    d = float(imp.D[index]) + K * T
    if K == 0:
        a, b, c = a[:n, :n], b[:n], c[:n]
    A, B, C, D = _lift(a, b, c, d, port.ticks)
    N = port.ticks
    S = np.linalg.inv(np.eye(N) + port.D @ D)
    Cy = S @ np.hstack([port.C, -port.D @ C])
    Fm = -(np.hstack([np.zeros((C.shape[0], port.A.shape[0])), C]) + D @ Cy)
    top = np.hstack([port.A, np.zeros((port.A.shape[0], A.shape[0]))]) + port.B @ Fm
    bot = np.hstack([np.zeros((A.shape[0], port.A.shape[0])), A]) + B @ Cy
    lam = np.linalg.eigvals(np.vstack([top, bot]))
    if K > 0:
        i = int(np.argmin(np.abs(lam - 1.0)))
        lam = np.delete(lam, i)
    return float(np.max(np.abs(lam))) if lam.size else 0.0


def _tustin_like(kind, value, damping, servo_period, r=0.999):
    """Nearly lossless positive-real operators (``r`` < 1 keeps ``A`` Schur):
    a mass ``M (2/T)(z - 1)/(z + r)`` (``Re = M (2/T)(1 - r)(1 - cos)/|z + r|^2
    >= 0``) or the Tustin spring ``K (T/2)(z + 1)/(z - 1) = K T z/(z - 1) - K
    T/2`` (lossless), each with a parallel damper."""
    from models.operators import Impedance

    T = servo_period
    if kind == "mass":
        M = value
        return Impedance(np.array([[-r]]), np.array([1.0]),
                         np.array([-2.0 * M * (1.0 + r) / T]), 2.0 * M / T + damping, 0.0, T)
    return Impedance(np.zeros((0, 0)), np.zeros(0), np.zeros(0), damping - value * T / 2.0,
                     value, T)


def servo_operator_plant(imp, *, k_d, index=0, **design):
    """The tick-rate linear loop (path, ``user="human"``) with a
    servo-timing operator, for a servo delay of at least one tick.

    With ``d >= 1`` the hand velocity of tick ``k`` is the command ``d``
    ticks old, a state of :func:`symbolic.plant_arrays`' delay line
    (``y[k] = v[k-d]``); the operator's force ``-(C x + D y + K (e + T y))``
    enters the velocity row through ``beta_h = c c_tau`` as the corrective
    force does (section 7 of DERIVATION.md), and its state follows
    ``x[k+1] = A x[k] + B y[k]``.  ``K_h`` and the human delay stay in the
    loop.

    Parameters
    ----------
    imp : models.operators.Impedance
    k_d : float
    index : int
        The operator (member) of ``imp``.
    **design
        Keywords of :func:`symbolic.plant_arrays` (no arm keywords, no
        controller elements; ``sensor_period`` one tick).

    Returns
    -------
    ndarray
        The closed loop's matrix (plant states, then the operator's).

    Raises
    ------
    ValueError
        Servo delay 0 (the loop is then implicit in the operator's
        feedthrough: use :func:`coupled_radius`), a lifted camera, an arm or
        controller keyword.
    """
    import symbolic

    for k in ("arm_mass", "arm_damping", "arm_stiffness", "force_filter_hz",
              "virtual_mass", "velocity_bandwidth_hz"):
        if design.get(k) not in (None, 0, 0.0):
            raise ValueError(f"{k}={design[k]!r} is not allowed here (the operator "
                             f"is the arm; no controller elements)")
    pa = symbolic.plant_arrays("path", "human", k_d=k_d, **design)
    A = np.asarray(pa.A, dtype=float)
    names = list(pa.state_names)
    T = float(design["servo_period"])
    d = int(round(float(design.get("servo_delay", 0.0)) / T))
    if d < 1:
        raise ValueError(f"servo_delay={design.get('servo_delay')!r} must be at least one "
                         f"tick here (with none use coupled_radius on the hand port)")
    if names[1] != "v[k-1]" or (d > 1 and names[d] != f"v[k-{d}]"):
        raise ValueError(f"the loop's states {names[:d + 1]} are not the tick model's "
                         f"(sensor_period must be one servo tick)")
    bh = float(design["c"]) * float(design["c_tau"])
    n, q = A.shape[0], imp.order
    out = np.zeros((n + q, n + q))
    out[:n, :n] = A
    yrow = np.zeros(n + q)
    yrow[d] = 1.0  # y[k] = v[k-d]
    erow = np.zeros(n + q)
    erow[0] = 1.0
    xrow = np.zeros((q, n + q))
    xrow[:, n:] = np.eye(q)
    K = float(imp.K[index])
    force = -(imp.C[index] @ xrow + (float(imp.D[index]) + K * T) * yrow + K * erow)
    out[1] += bh * force
    out[n:] += imp.A[index] @ xrow + np.outer(imp.B[index], yrow)
    return out


def worst_passive_operator(port, servo_period=_T, n_grid=12, damping=0.0):
    """The positive-real operator found to destabilise ``port`` most
    (largest :func:`coupled_radius`): nearly lossless masses and springs
    (:func:`_tustin_like`) and backward-Euler ones, each with a damper, over
    mass 1e-3-1e6 kg or stiffness 1-1e8 N/m and damping 1e-3-1e3 N s/m (log
    grid, then Nelder-Mead).  At ``N = 1`` the grid is seeded with
    Colgate-Hogan's construction: the lossless reactance ``-Im(1/Y)`` at the
    frequency of the most negative ``Re(1/Y)``.  ``damping`` (N s/m) is
    added to every candidate (the class of operators with at least that
    damping).

    Returns
    -------
    (Impedance, dict, float)
        The operator, its description and the radius.
    """
    from scipy.optimize import minimize

    from models.operators import Impedance

    T = servo_period
    rng_x = {"mass": (-3.0, 6.0), "spring": (0.0, 8.0)}

    def make(fam, x):
        kind, style = fam
        x = np.clip(np.asarray(x, dtype=float), [rng_x[kind][0], -3.0],
                    [rng_x[kind][1], 3.0])
        v, b = 10.0 ** x
        if style == "tustin":
            imp = _tustin_like(kind, v, b, T)
        else:
            imp = Impedance.from_branches([(kind, v), ("damper", b)], T)
        return imp.with_damping(damping), {"family": f"{kind} ({style})", kind: float(v),
                                           "damper": float(b) + damping}

    def rho(fam, x):
        try:
            return coupled_radius(port, make(fam, x)[0])
        except (ValueError, np.linalg.LinAlgError):
            return 0.0

    fams = [(k, st) for k in ("mass", "spring") for st in ("tustin", "euler")]
    seeds = []
    if port.ticks == 1:  # Colgate-Hogan: cancel the reactance where Re(1/Y) < 0
        th = np.pi * (np.arange(4096) + 0.5) / 4096
        Y = port.response(th)[:, 0, 0]
        Y = Y / (1.0 + damping * Y)  # the port with the class's damper
        i = int(np.argmin((1.0 / Y).real))
        X = -(1.0 / Y[i]).imag
        if X > 0:
            seeds.append((("mass", "tustin"), (math.log10(X * T / (2 * math.tan(th[i] / 2))),
                                               -3.0)))
        elif X < 0:
            seeds.append((("spring", "tustin"), (math.log10(-2 * X / (T / math.tan(th[i] / 2))),
                                                 -3.0)))
    best = (-1.0, None, None)
    for fam, x in seeds:
        v = rho(fam, x)
        if v > best[0]:
            best = (v, fam, x)
    for fam in fams:
        for x0 in np.linspace(*rng_x[fam[0]], n_grid):
            for x1 in np.linspace(-3, 3, n_grid // 2):
                v = rho(fam, (x0, x1))
                if v > best[0]:
                    best = (v, fam, (x0, x1))
    _, fam, x = best
    res = minimize(lambda q: -rho(fam, q), np.array(x, dtype=float), method="Nelder-Mead",
                   options=dict(xatol=1e-5, fatol=1e-12, maxiter=400))
    x = res.x if -res.fun >= best[0] else np.array(x)
    imp, desc = make(fam, x)
    return imp, desc, coupled_radius(port, imp)


def validate_passive(name="tick", *, design=None, n_operators=40, margin=None,
                     duration=6.0, e0=1e-6, seed=0, decay=1.0):
    """Random positive-real impedances against a passivity-certified design.

    Parameters
    ----------
    name : str
        A key of :data:`PASSIVE_DESIGNS` (ignored when ``design`` is given).
    design : dict, optional
        Model keywords with ``k_d`` (servo delay 0 for a certificate) and
        optionally ``operator_damping`` (N s/m): the class of operators
        with at least that damping (:func:`analysis.passivity`'s damped
        port); every random operator then has it added, and the worst
        operator without it is also run inside (``linear["undamped_worst"]``).
    n_operators : int
        Random operators (:func:`random_passive_impedances`).
    margin : float, optional
        ``k_d`` outside is ``kd_max + margin`` (default ``0.02 kd_max``).
    duration, e0, seed, decay
        As for :func:`validate_box`.

    Returns
    -------
    OperatorValidation
    """
    from models.params import paper_design

    from .passivity import hand_port, passivity

    t0 = time.perf_counter()
    dsg = paper_design("path", "human")
    dsg.update(human_gain=0.0, human_delay=0.0)
    dsg.update(PASSIVE_DESIGNS[name] if design is None else design)
    k_in = float(dsg.pop("k_d"))
    b = float(dsg.pop("operator_damping", 0.0))
    p = passivity("path", "human", k_d=k_in, kd_grid=20, operator_damping=b, **dsg)
    if not p.certified or p.kd_max is None:
        raise ValueError(f"the design {name!r} is not certified by analysis.passivity "
                         f"({p.reason})")
    k_out = p.kd_max + (0.02 * p.kd_max if margin is None else margin)
    rng = np.random.default_rng(seed)
    imp, labels = random_passive_impedances(rng, n_operators, float(dsg["servo_period"]))
    imp = imp.with_damping(b)
    port_in = hand_port("path", "human", k_d=k_in, **dsg)
    lin = [coupled_radius(port_in, imp, i) for i in range(imp.members)]
    ratio, growth, ticks = _canonical_run(dsg, k_in, imp, e0, duration, 1)
    groups = {}
    for kind in ("branches", "cayley"):
        sel = [i for i, lab in enumerate(labels) if lab.startswith(kind)]
        groups[kind] = dict(late_early=float(np.max(ratio[sel])),
                            late_initial=float(np.max(growth[sel])))
    port_out = hand_port("path", "human", k_d=k_out, **dsg)
    wimp, wbr, wrho = worst_passive_operator(port_out, float(dsg["servo_period"]),
                                             damping=b)
    undamped = None
    if b > 0:  # the class's damper matters: the worst operator without it
        uimp, ubr, urho = worst_passive_operator(port_in, float(dsg["servo_period"]))
        _, g_u, _ = _canonical_run(dsg, k_in, uimp, e0, duration, 1)
        undamped = dict(operator=ubr, radius_inside=urho, late_initial_inside=float(g_u[0]))
    r_out, g_out, _ = _canonical_run(dsg, k_out, wimp, e0, duration, 1)
    r_in_w, g_in_w, _ = _canonical_run(dsg, k_in, wimp, e0, duration, 1)
    # growth per tick of the worst operator outside: the simulator's
    # envelope (first fifth to last fifth: 4/5 of the run apart) against
    # the linear closed loop's ln(rho)/N
    rate_sim = math.log(r_out[0]) / (0.8 * ticks) if np.isfinite(r_out[0]) else math.inf
    rate_lin = math.log(wrho) / port_out.ticks
    ok = all(v["late_early"] < decay and v["late_initial"] < decay
             for v in groups.values())
    notes = [f"initial error {e0:g} m, duration {duration:g} s, servo-rate timing "
             f"(the operator acts on the current tick's motion; implicit solve per "
             f"tick with no servo delay); human_gain 0 (the port's termination is "
             f"the operator alone)"]
    gap = None
    if wrho < 1.0:
        # where does the worst LTI operator found first destabilise?
        prev = k_out
        for kd in np.linspace(k_out, 0.999, 41)[1:]:
            r = worst_passive_operator(hand_port("path", "human", k_d=float(kd), **dsg),
                                       float(dsg["servo_period"]), n_grid=8,
                                       damping=b)[2]
            if r > 1.0:
                gap = dict(k_d_stable=float(prev), k_d_destabilised=float(kd),
                           radius=float(r))
                break
            prev = float(kd)
        where = ("from k_d in ({k_d_stable:.6g}, {k_d_destabilised:.6g}]".format(**gap)
                 if gap else "up to k_d 0.999")
        notes.append(
            f"no LTI positive-real operator found destabilises k_d {k_out:.6g} (largest "
            f"linear radius {wrho:.6g}); the worst found does {where}"
            + (f": the lifted port's criterion (N = {port_out.ticks}) also covers "
               f"N-periodic operators, so its kd_max can be conservative for LTI ones"
               if port_out.ticks > 1 else ""))
    return OperatorValidation(
        kind="passive", design=dict(dsg, name=name),
        certificate=dict(passive=bool(p.passive), certified=bool(p.certified),
                         operator_damping=b, damping_margin=p.damping_margin,
                         kd_max=p.kd_max, criterion=p.criterion["name"]),
        k_d_inside=k_in, k_d_outside=k_out,
        operators={k: sum(lab.startswith(k) for lab in labels) for k in groups},
        ticks=ticks, ratio_inside=groups,
        ratio_outside=dict(late_early=float(r_out[0]), late_initial=float(g_out[0])),
        worst_operator=wbr,
        linear=dict(max_radius_inside=float(max(lin)), radius_outside_worst=wrho,
                    radius_inside_worst=coupled_radius(port_in, wimp),
                    growth_per_tick_outside_linear=rate_lin,
                    growth_per_tick_outside_simulated=rate_sim,
                    worst_at_inside_late_initial=float(g_in_w[0]),
                    lti_destabilised_from=gap, undamped_worst=undamped),
        stable_inside=bool(ok), unstable_outside=bool(g_out[0] > 1.0), decay=decay,
        seconds=time.perf_counter() - t0, notes=notes)
