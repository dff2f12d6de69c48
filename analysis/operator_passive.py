r"""A passive design against positive-real operators: :func:`validate_passive`.

The campaign is described in :mod:`analysis.operator_validation`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .operator_result import _T, OperatorValidation, _canonical_run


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
    from models.operators import Impedance, _circle_response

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
            G = _circle_response(a, b, c, d)   # the frequencies cayley checks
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
    from .zwidth import _coupled_matrix

    lam = np.linalg.eigvals(_coupled_matrix(port, *_lift(a, b, c, d, port.ticks)))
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
