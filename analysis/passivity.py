r"""Passivity of the fixture as felt at the operator's hand (issue 13).

The port
--------
The robot with the fixture active, seen from the hand, is a discrete-time
port from the hand force ``f[k]`` (sampled by the force sensor at servo tick
``k``; N, or N m on the cone) to the hand velocity ``y[k]`` applied over
tick ``k`` (m/s, or rad/s): ``y[k] = (e[k+1] - e[k]) / T`` along the
fixture's error direction (``direction="normal"``), or the velocity along
``D`` (``direction="preferred"``).  The fixture loop is closed inside the
port; the operator's own corrective force (``K_h``) and arm are removed: the
operator is the termination.  Built from the tick model of
:mod:`symbolic.plants` (same coefficients, lambdified from the sympy
derivation): per tick

.. math::

    v[k] = \beta_e e[k] + \kappa_m(i) \beta_m s\, e_{held} + \kappa_h \beta_h f[k],
    \qquad e[k+1] = e[k] + T v[k - d],\qquad y[k] = v[k - d],

with ``beta_h = c c_tau`` (where the human's and the arm's force enter),
``kappa`` the cone's rotation factors (section 6 of symbolic/DERIVATION.md;
1 on the path) and ``e_held = e[(j - L) N]`` the camera's sample held over
frame ``j``.  With a camera frame of ``N > 1`` ticks the port is periodic; it
is lifted to the frame rate (``N`` inputs, ``N`` outputs), whose passivity
is the periodic port's.  Along ``D`` the linearisation at zero error has no
fixture feedback: ``y = c f`` delayed by ``d`` ticks (``v = c f`` on the
fixture's preferred direction, eq. 8 with ``D_g = D`` at ``u = 0``).

The criterion
-------------
Discrete-time form of the Colgate-Hogan coupled-stability theorem (Colgate
and Hogan, "Robust control of dynamically interacting systems", Int. J.
Control 48(1), 1988; the sampled-data setting of Colgate and Schenkel,
"Passivity of a class of sampled-data systems: application to haptic
interfaces", J. Robotic Systems 14(1), 1997): the port is coupled-stable
with every passive operator iff it is positive real, i.e. stable with
``He Y(e^{j theta}) = (Y + Y^H)/2 >= 0`` for all ``theta``.  Operators with
at least a damping ``b``, ``Z_h = b + Z_p`` (``Z_p`` passive), are covered
iff the port with the damper attached, ``Y_b = Y (I + b Y)^{-1}``, is
positive real: stable, and ``He Y + b Y^H Y >= 0`` on the unit circle
(``Re Y + b |Y|^2 >= 0`` for one input).  Both conditions are checked; the
circle condition alone (``b >= max -Re(1/Y)``, the ``damping_margin``) is
not enough: for an admittance a damper large enough for it can itself
destabilise the port (``Y = c z^-1``: ``b > 1/c``).

Assumptions: the operator is a linear time-invariant impedance at the servo
rate, positive real from the hand-velocity sequence ``y`` to the force
sequence ``f`` (as a passively discretised continuous impedance is, e.g.
backward-Euler mass-spring-damper chains); the robot is the linearised
model (zero error, nominal force); the lifted port's operator is the
lifted operator (``b I`` for a damper).

A port with no feedthrough (any servo delay ``d >= 1``) is never positive
real for any operator damping: the mean of ``tr He Y_b`` over the unit
circle is ``tr He Y_b(infinity) = 0``, so ``He Y_b >= 0`` would force
``He Y_b = 0``.  The result says so (``certified_damping = None``, with this
reason), and ``kd_max`` is None.

Numerics: the circle condition is evaluated on ``n_freq`` frequencies with
a bounded scalar refinement around each sampled minimum; it is a sampled
check, not a certificate between samples (``proof`` in the result says
which parts are proved).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["HandPort", "Passivity", "hand_port", "passivity", "port_response"]

_DIRECTIONS = ("normal", "preferred")
_REFERENCES = (
    "Colgate J.E., Hogan N., Robust control of dynamically interacting "
    "systems, Int. J. Control 48(1):65-88, 1988 (coupled stability iff "
    "positive real); Colgate J.E., Schenkel G.G., Passivity of a class of "
    "sampled-data systems: application to haptic interfaces, J. Robotic "
    "Systems 14(1):37-47, 1997")


@dataclass(frozen=True)
class HandPort:
    """The hand port ``f -> y`` as a (lifted) discrete-time state space.

    Attributes
    ----------
    A, B, C, D : ndarray
        ``(n, n)``, ``(n, N)``, ``(N, n)``, ``(N, N)``: the state space at
        the frame rate (``N`` ticks a frame; ``N = 1``: the servo rate).
    dt : float
        Sample time of the (lifted) port (s).
    servo_period : float
        ``T`` (s).
    ticks : int
        ``N``.
    units : dict
        ``force``, ``velocity``, ``damping``, ``stiffness`` unit strings.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    servo_period: float
    ticks: int
    units: dict = field(default_factory=dict)

    def response(self, theta):
        """Lifted ``Y(e^{j theta})``, shape ``(len(theta), N, N)``."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        n = self.A.shape[0]
        if n == 0:
            return np.broadcast_to(self.D, theta.shape + self.D.shape).astype(complex)
        zI = np.exp(1j * theta)[:, None, None] * np.eye(n)
        X = np.linalg.solve(zI - self.A, np.broadcast_to(self.B, theta.shape + self.B.shape))
        return self.C @ X + self.D

    def with_damper(self, b):
        """``(A_b, B_b, C_b, D_b)`` of ``Y_b = Y (I + b Y)^{-1}`` (the port
        with a damper ``b`` on the hand: ``f = f_ext - b y``)."""
        N = self.ticks
        S = np.linalg.inv(np.eye(N) + b * self.D)
        A = self.A - b * self.B @ S @ self.C
        B = self.B @ S
        C = S @ self.C
        D = self.D @ S
        return A, B, C, D


def _units(task):
    if task == "path":
        return dict(force="N", velocity="m/s", damping="N s/m", stiffness="N/m")
    return dict(force="N m", velocity="rad/s", damping="N m s/rad",
                stiffness="N m/rad")


def hand_port(task, user, *, direction="normal", c, c_tau, k_d, force,
              servo_period, servo_delay=0.0, sensor_period=None,
              sensor_latency=0.0, error_scale=1.0, human_gain=0.0,
              human_delay=0.0, arm_mass=0.0, arm_damping=0.0,
              arm_stiffness=0.0, lever_arm=0.1):
    """The robot as felt at the hand: the port from hand force to velocity.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
        Names the design; the port is the same for both (the operator,
        corrective force and arm included, is the termination, so
        ``human_gain``, ``human_delay`` and the arm keywords are accepted,
        validated and not used).
    direction : {"normal", "preferred"}
        Along the fixture's error direction (the fixture loop closed inside)
        or along ``D`` (``y = c f`` delayed ``d`` ticks).
    c, c_tau, k_d, force, servo_period, servo_delay, sensor_period,
    sensor_latency, error_scale
        As for :func:`symbolic.plant_arrays` (scalars).

    Returns
    -------
    HandPort
    """
    from symbolic import plants

    if direction not in _DIRECTIONS:
        raise ValueError(f"direction={direction!r} is not one of {_DIRECTIONS}")
    # validate everything as the linear model does (human keywords included)
    plants.plant_arrays(task, user, c=c, c_tau=c_tau, k_d=k_d, force=force,
                        servo_period=servo_period, servo_delay=servo_delay,
                        sensor_period=sensor_period, sensor_latency=sensor_latency,
                        error_scale=error_scale, human_gain=human_gain,
                        human_delay=human_delay, arm_mass=arm_mass,
                        arm_damping=arm_damping, arm_stiffness=arm_stiffness,
                        lever_arm=lever_arm)
    p, shape, st, T, dt = plants._validate(
        task, "human", c, c_tau, k_d, force, 0.0, error_scale, servo_period,
        servo_delay, sensor_period, sensor_latency, 0.0)
    if shape != ():
        raise ValueError(f"hand_port needs scalar parameters (got shape {shape})")
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    units = _units(task)
    if direction == "preferred":
        cD = float(p["c"])
        return _delay_port(cD, d, T, units)
    be, bm, bh = (float(x) for x in plants._coefficients(task, "human", p, shape))
    km, kh = plants._rotation(task, "human", p, shape, st, T)
    km = np.ones(N) if km is None else np.asarray(km, dtype=float).reshape(N)
    kh = 1.0 if kh is None else float(kh)
    s = float(p["error_scale"])
    bf = bh * kh
    # tick state xi = [e, v[k-1] .. v[k-d]]; frame registers e[(j-1)N]..e[(j-L)N]
    nt = 1 + d
    n = nt + L
    M = np.zeros((nt, nt))
    g = np.zeros(nt)   # per unit of kappa_m(i) * e_held
    h = np.zeros(nt)   # per unit force
    c_row = np.zeros(nt)
    if d == 0:
        M[0, 0] = 1.0 + T * be
        g[0], h[0] = T * bm * s, T * bf
        c_row[0], dx, df = be, bm * s, bf
    else:
        M[0, 0], M[0, d] = 1.0, T
        M[1, 0] = be
        for i in range(2, d + 1):
            M[i, i - 1] = 1.0
        g[1], h[1] = bm * s, bf
        c_row[d], dx, df = 1.0, 0.0, 0.0
    S = np.zeros(n)  # picks the held sample from the frame-start state
    S[0 if L == 0 else nt + L - 1] = 1.0
    P = np.zeros((nt, n))
    P[:, :nt] = np.eye(nt)
    Q = np.zeros((nt, N))
    C = np.zeros((N, n))
    Dm = np.zeros((N, N))
    for i in range(N):
        C[i] = c_row @ P + dx * km[i] * S
        Dm[i] = c_row @ Q
        Dm[i, i] += df
        P = M @ P + km[i] * np.outer(g, S)
        Q = M @ Q
        Q[:, i] += h
    A = np.zeros((n, n))
    A[:nt] = P
    B = np.zeros((n, N))
    B[:nt] = Q
    for ell in range(L):  # e[(j)N] -> register 1, register l -> l + 1
        A[nt + ell, 0 if ell == 0 else nt + ell - 1] = 1.0
    return HandPort(A, B, C, Dm, float(dt), T, N, units)


def _delay_port(c, d, T, units):
    """``y[k] = c f[k - d]`` at the servo rate."""
    if d == 0:
        return HandPort(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                        np.array([[c]]), T, T, 1, units)
    A = np.zeros((d, d))
    for i in range(1, d):
        A[i, i - 1] = 1.0
    B = np.zeros((d, 1))
    B[0, 0] = c
    C = np.zeros((1, d))
    C[0, d - 1] = 1.0
    return HandPort(A, B, C, np.zeros((1, 1)), T, T, 1, units)


# --------------------------------------------------------------------------
# frequency-domain quantities
# --------------------------------------------------------------------------
def port_response(port, omega):
    """Time-invariant component ``H_0(e^{j omega T})`` of the (periodic)
    port: the response at the input's own frequency ``omega`` (rad/s),
    ``H_0 = (1/N) w^H Y(e^{j omega N T}) w`` with ``w_i = e^{j omega T i}``;
    ``Y`` itself when ``N = 1``."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    T, N = port.servo_period, port.ticks
    Y = port.response(omega * T * N)
    w = np.exp(1j * np.outer(omega * T, np.arange(N)))
    return np.einsum("ki,kij,kj->k", w.conj(), Y, w) / N


def _margin_curve(port, theta, b=0.0):
    """``lambda_min(He Y + b Y^H Y)`` and the damping needed,
    ``-lambda_min(He Y^{-1})`` (inf where ``Y`` is singular), per theta."""
    Y = port.response(theta)
    He = 0.5 * (Y + np.conj(np.swapaxes(Y, -1, -2)))
    G = He + b * np.conj(np.swapaxes(Y, -1, -2)) @ Y
    lam = np.linalg.eigvalsh(G)[:, 0]
    need = np.full(theta.shape, math.inf)
    cond = np.linalg.cond(Y)
    ok = cond < 1e12
    if np.any(ok):
        Yi = np.linalg.inv(Y[ok])
        Hi = 0.5 * (Yi + np.conj(np.swapaxes(Yi, -1, -2)))
        need[ok] = -np.linalg.eigvalsh(Hi)[:, 0]
    return lam, need


def _refined_max(f, theta, values):
    """Largest of ``values`` refined by a bounded scalar search around the
    best few grid points."""
    from scipy.optimize import minimize_scalar

    best = float(np.max(values))
    if not np.isfinite(best):
        return best
    idx = np.argsort(values)[-5:]
    step = theta[1] - theta[0]
    for i in idx:
        lo, hi = max(1e-9, theta[i] - step), min(math.pi, theta[i] + step)
        if hi <= lo:
            continue
        r = minimize_scalar(lambda t: -f(t), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-12 * max(1.0, hi)})
        best = max(best, -float(r.fun))
    return best


def _spectral_radius(A):
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def _io_radius(A, B, C):
    """Spectral radius over the modes seen from the port: eigenvalues on the
    unit circle (within 1e-12) that are uncontrollable from ``f`` or
    unobservable in ``y`` (PBH test; e.g. the hand position when the
    fixture is off, ``k_d = 0``) are left out; any mode outside the circle
    counts."""
    if not A.size:
        return 0.0
    lam = np.linalg.eigvals(A)
    keep = []
    n = A.shape[0]
    scale = max(1.0, float(np.max(np.abs(A))))
    for z in lam:
        if abs(abs(z) - 1.0) <= 1e-12:
            M = z * np.eye(n) - A
            sc = np.linalg.svd(np.hstack([M, B]), compute_uv=False)[-1]
            so = np.linalg.svd(np.vstack([M, C]), compute_uv=False)[-1]
            if min(sc, so) <= 1e-9 * scale:
                continue
        keep.append(abs(z))
    return float(max(keep)) if keep else 0.0


@dataclass(frozen=True)
class Passivity:
    """Passivity of the hand port (see the module docstring).

    Attributes
    ----------
    passive : bool
        Positive real (stable, ``He Y >= 0`` at every sampled frequency):
        coupled-stable with every passive operator.
    certified : bool
        Positive real with the stated ``operator_damping`` attached (True
        when ``passive``).
    operator_damping : float
        The damping every operator is assumed to have (``b``).
    damping_margin : float or None
        ``max -lambda_min(He Y^{-1})`` over the circle: the operator damping
        the circle condition needs beyond the port's (<= 0 when ``He Y >=
        0``); None when the port does not move (``Y = 0``).
    certified_damping : float or None
        Smallest damping found (circle condition and the stability of
        ``Y_b``) that certifies every operator with at least that damping;
        None when none does (``reason`` says why).
    damper_stable : bool
        ``Y_b`` at ``b = max(damping_margin, operator_damping)`` is stable.
    spectral_radius : float
        Of the port's own ``A`` (the fixture loop with the hand free),
        without hidden modes on the unit circle (the hand position when
        ``k_d = 0``).
    kd_max : float or None
        Largest ``k_d`` for which ``certified`` holds (grid and bisection),
        None if none.
    rendered_damping, rendered_stiffness : float
        Low-frequency fit ``Z(j w) ~ B + K/(j w)`` of ``Z = 1/H_0`` at
        ``fit_frequency`` (units in ``units``); inf when ``Y = 0``.
    frequency : ndarray
        rad/s (the tick-rate grid up to the Nyquist frequency ``pi/T``).
    response : ndarray (complex)
        ``H_0`` at ``frequency``.
    passivity_index : ndarray
        ``lambda_min (He Y + b Y^H Y)(e^{j theta})`` on the lifted grid ``theta =
        frequency * dt``, wrapped to ``[0, pi]``.
    criterion : dict
        ``name``, ``reference``, ``assumptions``.
    proof, reason : str
    """

    task: str
    user: str
    direction: str
    passive: bool
    certified: bool
    operator_damping: float
    damping_margin: float | None
    certified_damping: float | None
    damper_stable: bool
    spectral_radius: float
    kd_max: float | None
    rendered_damping: float
    rendered_stiffness: float
    fit_frequency: float
    frequency: np.ndarray
    response: np.ndarray
    passivity_index: np.ndarray
    lifted_theta: np.ndarray
    ticks: int
    units: dict
    criterion: dict
    proof: str
    reason: str
    parameters: dict

    def to_dict(self):
        """JSON-ready dict (arrays as lists; complex as ``[re, im]``)."""
        out = {k: getattr(self, k) for k in (
            "task", "user", "direction", "passive", "certified",
            "operator_damping", "damping_margin", "certified_damping",
            "damper_stable", "spectral_radius", "kd_max", "rendered_damping",
            "rendered_stiffness", "fit_frequency", "ticks", "units",
            "criterion", "proof", "reason", "parameters")}
        out["frequency_response"] = {
            "frequency": self.frequency.tolist(),
            "real": self.response.real.tolist(),
            "imag": self.response.imag.tolist(),
            "lifted_theta": self.lifted_theta.tolist(),
            "passivity_index": self.passivity_index.tolist(),
        }
        return out


def _check_port(port, b, theta):
    """``(certified, damping_margin, damper_stable, lam)`` at damping ``b``."""
    zero = not (np.any(port.D) or (np.any(port.B) and np.any(port.C)))
    rho = _io_radius(port.A, port.B, port.C)
    if zero:  # no motion: no power exchanged, stable whatever the operator
        return rho < 1.0, None, True, np.zeros(theta.shape)
    lam, need = _margin_curve(port, theta, b)

    def need_at(t):
        return float(_margin_curve(port, np.array([t]))[1][0])

    margin = _refined_max(need_at, theta, need)
    bb = max(b, margin) if np.isfinite(margin) else b
    damper_stable = _io_radius(*port.with_damper(bb)[:3]) < 1.0
    ok = margin <= b and _io_radius(*port.with_damper(b)[:3]) < 1.0
    return bool(ok), float(margin), bool(damper_stable), lam


def _strictly_causal(port):
    return bool(np.all(np.diag(port.D) == 0.0))


def _certified_damping(port, margin, theta):
    """Smallest damping on a geometric scan at and above ``margin`` whose
    ``Y_b`` is stable (then positive real: ``b >= margin``), or None."""
    if margin is None:
        return 0.0
    if not np.isfinite(margin) or _strictly_causal(port):
        return None
    b0 = max(margin, 0.0)
    if _io_radius(*port.with_damper(b0)[:3]) < 1.0:
        return float(b0)
    for b in (b0 * (1 + 1e-9) + 1e-12) * np.geomspace(1.0, 1e4, 41):
        if _io_radius(*port.with_damper(b)[:3]) < 1.0:
            return float(b)
    return None


def passivity(task, user, *, direction="normal", operator_damping=0.0,
              n_freq=1025, kd_grid=40, **design):
    """Is the fixture coupled-stable with every passive operator?

    Parameters
    ----------
    task, user : str
        As for :func:`symbolic.plant_arrays`.
    direction : {"normal", "preferred"}
    operator_damping : float, optional
        ``b >= 0`` (N s/m; N m s/rad on the cone): certify operators with
        at least this damping (default 0: every passive operator).
    n_freq : int, optional
        Frequencies of the circle check (16 to 100 000).
    kd_grid : int, optional
        ``k_d`` grid of the ``kd_max`` search on ``[0, 0.999]`` (2 to 1000;
        bisection refines the last certified point).
    **design
        The model keywords (:func:`hand_port`); missing ones take
        :func:`models.params.paper_design`.

    Returns
    -------
    Passivity
    """
    from models.params import paper_design

    b = float(operator_damping)
    if not (b >= 0.0 and math.isfinite(b)):
        raise ValueError(f"operator_damping={operator_damping!r} must be finite "
                         f"and >= 0 (N s/m; N m s/rad on the cone)")
    if not (isinstance(n_freq, (int, np.integer)) and 16 <= n_freq <= 100_000):
        raise ValueError(f"n_freq={n_freq!r} must be an integer in [16, 100000]")
    if not (isinstance(kd_grid, (int, np.integer)) and 2 <= kd_grid <= 1000):
        raise ValueError(f"kd_grid={kd_grid!r} must be an integer in [2, 1000]")
    kw = paper_design(task, user) if task in ("rcm", "path") and user in (
        "perfect", "human") else {}
    kw.update(design)
    port = hand_port(task, user, direction=direction, **kw)
    theta = math.pi * (np.arange(n_freq) + 0.5) / n_freq  # open (0, pi)
    ok, margin, damper_stable, lam = _check_port(port, b, theta)
    rho = _io_radius(port.A, port.B, port.C)
    passive = _check_port(port, 0.0, theta)[0] if b > 0 else ok
    cert_b = _certified_damping(port, margin, theta)
    if margin is None:
        reason = "the port does not move (Y = 0: c_tau = 0): no power is exchanged"
    elif _strictly_causal(port):
        reason = ("the port has no feedthrough (servo delay of "
                  f"{round(float(kw.get('servo_delay', 0.0)) / port.servo_period)} ticks): "
                  "not positive real for any operator damping (the mean of tr He Y_b "
                  "over the unit circle is tr He Y_b(inf) = 0)")
    elif rho >= 1.0:
        reason = f"the port is unstable with the hand free (spectral radius {rho:.6g})"
    elif ok:
        reason = "positive real" + (f" with the operator damping {b:g}" if b else "")
    else:
        reason = (f"He Y + b Y^H Y < 0 at some frequency (needs b >= {margin:.6g})"
                  if margin > b else "the port with the damper is unstable")
    # kd_max
    kd_max = None
    if not (direction == "preferred" or margin is None or _strictly_causal(port)):
        def holds(kd):
            kk = dict(kw, k_d=float(kd))
            return _check_port(hand_port(task, user, direction=direction, **kk),
                               b, theta)[0]
        grid = np.linspace(0.0, 0.999, kd_grid)
        flags = [holds(x) for x in grid]
        if any(flags):
            i = max(j for j, f in enumerate(flags) if f)
            lo = grid[i]
            if i + 1 < len(grid):
                hi = grid[i + 1]
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if holds(mid) else (lo, mid)
            kd_max = float(lo)
    elif direction == "preferred" and ok:
        kd_max = 0.999  # k_d does not enter the preferred port
    # rendered impedance at a low frequency
    T = port.servo_period
    w_fit = 1e-3 / (T * port.ticks)
    H = port_response(port, np.array([w_fit]))[0]
    if H == 0:
        Br = Kr = math.inf
    else:
        Z = 1.0 / H
        Br, Kr = float(Z.real), float(-w_fit * Z.imag)
    freq = np.linspace(0.0, math.pi / T, n_freq)[1:]
    resp = port_response(port, freq)
    lifted = np.abs(np.angle(np.exp(1j * freq * port.dt)))
    idx = np.clip(np.round(lifted / math.pi * n_freq - 0.5).astype(int), 0, n_freq - 1)
    criterion = dict(
        name="positive realness of the hand port (discrete-time Colgate-Hogan "
             "coupled stability); with operator damping b: Y (I + b Y)^-1 "
             "positive real",
        reference=_REFERENCES,
        assumptions=(
            "operator: LTI, positive real at the servo rate from the hand "
            "velocity over each tick to the sampled force (a passively "
            "discretised continuous impedance); robot: the linearised model at "
            "zero error and nominal force; lifted port (camera frame of N "
            "ticks) with the lifted operator"))
    proof = ("stability: eigenvalues; circle condition: sampled at "
             f"{n_freq} frequencies on [0, pi] with bounded refinement (not a "
             "certificate between samples); no-feedthrough ports: proved "
             "non-certifiable (mean-value identity)")
    params = dict(kw)
    return Passivity(
        task=task, user=user, direction=direction, passive=bool(passive),
        certified=bool(ok), operator_damping=b, damping_margin=margin,
        certified_damping=cert_b, damper_stable=bool(damper_stable),
        spectral_radius=rho, kd_max=kd_max, rendered_damping=Br,
        rendered_stiffness=Kr, fit_frequency=float(w_fit), frequency=freq,
        response=resp, passivity_index=lam[idx], lifted_theta=lifted,
        ticks=port.ticks, units=port.units, criterion=criterion, proof=proof,
        reason=reason, parameters=params)
