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

A coupled fixture (a turning error frame: the ``m`` components couple)
has an ``m x m`` port, force vector to velocity vector along its error
frame (:func:`hand_port`); the criterion is the same with matrices: stable,
and ``He Y(e^{j theta}) = (Y + Y^H)/2`` positive semidefinite on the unit
circle (its least eigenvalue ``>= 0``; the multiport form of the
Colgate-Hogan theorem, the passivity theorem for ``m``-ports), and with an
operator damping ``b`` on every component (``b I``) the least eigenvalue of
``He Y + b Y^H Y`` (the damping margin: the smallest such ``b``, the
deficit of the least eigenvalue in damping units).  The exact test of
:mod:`analysis.kyp` is written for ``N x N`` ports and applies unchanged.

Numerics: the circle condition is decided by the exact unit-circle
crossings of the Popov function (the symplectic pencil of
:mod:`analysis.kyp`, with the port's DC zero deflated), the damping margin
bracketed by the same test (proved at the upper end), and ``kd_max`` by
bisection on it; the ``n_freq`` frequency grid is a cross-check (a grid
point that fails is itself a counterexample).  Where the pencil is singular
the grid decides and ``method`` and ``proof`` say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._passive_grid import (  # noqa: F401  (the sampled grid: cross-check, fallback)
    LAMBDA_TOL, _circle_ok, _damping_margin, _lam, _margin_curve, _refined_max)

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
    channels : int
        ``m``: the force and velocity components per tick (1 but for a
        coupled fixture's ``m x m`` port, whose inputs and outputs are
        ordered tick-major: index ``i m + j`` is component ``j`` of tick
        ``i``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    servo_period: float
    ticks: int
    units: dict = field(default_factory=dict)
    channels: int = 1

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
        N = self.D.shape[0]
        S = np.linalg.inv(np.eye(N) + b * self.D)
        A = self.A - b * self.B @ S @ self.C
        B = self.B @ S
        C = S @ self.C
        D = self.D @ S
        return A, B, C, D


def _units(task):
    from models.fixtures.registry import task_family

    if task_family(task) == "path":
        return dict(force="N", velocity="m/s", damping="N s/m", stiffness="N/m")
    return dict(force="N m", velocity="rad/s", damping="N m s/rad",
                stiffness="N m/rad")


def hand_port(task, user, *, direction="normal", c, c_tau, k_d, force,
              servo_period, servo_delay=0.0, sensor_period=None,
              sensor_latency=0.0, error_scale=1.0, human_gain=0.0,
              human_delay=0.0, arm_mass=0.0, arm_damping=0.0,
              arm_stiffness=0.0, lever_arm=0.1, force_filter_hz=None,
              virtual_mass=0.0, velocity_bandwidth_hz=None):
    """The robot as felt at the hand: the port from hand force to velocity.

    Parameters
    ----------
    task : {"rcm", "path"} or models.fixtures.Fixture
        A fixture whose loop is decoupled copies gives one copy's port (its
        coefficients and turning-frame factors, as
        :func:`symbolic.plant_arrays`); a coupled fixture (a tube about a
        helix) gives its ``m x m`` port along the error frame
        (:func:`_coupled_port`: the force and velocity vectors of the ``m``
        error components, with the coefficient matrices of its loop model;
        ``HandPort.channels = m``); along ``D`` its port is the scalar one.
    user : {"perfect", "human"}
        Names the design; the port is the same for both (the operator,
        corrective force and arm included, is the termination, so
        ``human_gain``, ``human_delay`` and the arm keywords are accepted,
        validated and not used).
    direction : {"normal", "preferred"}
        Along the fixture's error direction (the fixture loop closed inside)
        or along ``D`` (``y = c f`` delayed ``d`` ticks, through the same
        controller elements).
    c, c_tau, k_d, force, servo_period, servo_delay, sensor_period,
    sensor_latency, error_scale
        As for :func:`symbolic.plant_arrays` (scalars).
    force_filter_hz, virtual_mass, velocity_bandwidth_hz
        The controller elements of :mod:`symbolic.controller`, entering as
        there (the hand force through the filter; the mass as the lag
        ``mu[k] = mu[k-1] + beta_m (v*[k] - mu[k-1])`` with ``beta_m = 1 -
        exp(-T/(m_v c_dir))``, ``c_dir = c c_tau`` along the error and ``c``
        along ``D``; the velocity loop on the delayed command, its output
        the hand velocity).  On the cone the velocity loop is the 2-D
        base-frame lag of :mod:`symbolic.controller` in the turning frame
        (``xi[k] = (1 - alpha_v) e^{j alpha} xi[k-1] + alpha_v e^{j d alpha}
        mu[k-d]``, hand velocity ``Re(K_0 xi)``), along the error direction
        only (``direction="preferred"`` with it is refused: the linear model
        has no derived D-component of the turning lag).

    Returns
    -------
    HandPort
    """
    from symbolic import plants
    from symbolic.controller import _lag_coefficients, controller_dynamics

    coupled = False
    if not (isinstance(task, str) and task in ("rcm", "path")):
        # a fixture: one decoupled copy's port (its coefficients and turning
        # factors, as the loop model's); a coupled fixture's hand is an m x m
        # port (force vector to velocity vector, _coupled_port)
        from models.fixtures.registry import as_task

        from .coupled import is_coupled

        task = as_task(task)
        coupled = is_coupled(task, "human")
    if direction not in _DIRECTIONS:
        raise ValueError(f"direction={direction!r} is not one of {_DIRECTIONS}")
    # validate everything as the linear model does (human keywords included)
    (_check_coupled if coupled else plants.plant_arrays)(task, user, c=c, c_tau=c_tau, k_d=k_d, force=force,
                        servo_period=servo_period, servo_delay=servo_delay,
                        sensor_period=sensor_period, sensor_latency=sensor_latency,
                        error_scale=error_scale, human_gain=human_gain,
                        human_delay=human_delay, arm_mass=arm_mass,
                        arm_damping=arm_damping, arm_stiffness=arm_stiffness,
                        lever_arm=lever_arm, force_filter_hz=force_filter_hz,
                        virtual_mass=virtual_mass,
                        velocity_bandwidth_hz=velocity_bandwidth_hz)
    cd = controller_dynamics(force_filter_hz, virtual_mass, velocity_bandwidth_hz,
                             task=task)
    if task == "rcm" and cd.velocity_bandwidth_hz is not None and direction == "preferred":
        raise ValueError(
            f"velocity_bandwidth_hz={velocity_bandwidth_hz!r} is not supported by the "
            f"hand port along D on the cone (allowed: None): the base-frame lag "
            f"turns with the tool and couples D with the error direction, and the "
            f"linear model (symbolic.controller) derives only the error direction's "
            f"rate Re(K_0 xi); use direction='normal' or task='path'")
    for name, v in (("force_filter_hz", force_filter_hz), ("virtual_mass", virtual_mass),
                    ("velocity_bandwidth_hz", velocity_bandwidth_hz)):
        if v is not None and np.ndim(v):
            raise ValueError(f"{name} must be a scalar for hand_port (got shape "
                             f"{np.shape(v)})")
    p, shape, st, T, dt = plants._validate(
        task, "human", c, c_tau, k_d, force, 0.0, error_scale, servo_period,
        servo_delay, sensor_period, sensor_latency, 0.0)
    if shape != ():
        raise ValueError(f"hand_port needs scalar parameters (got shape {shape})")
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    units = _units(task)
    cdir = float(p["c"]) if direction == "preferred" else float(p["c"] * p["c_tau"])
    bff, bmv, av = _lag_coefficients(cd, T, np.asarray(float(p["c"])),
                                     np.asarray(cdir / float(p["c"])))
    if direction == "preferred":
        be = bm = 0.0
        bf = cdir
        km = np.zeros(N)
    elif coupled:  # unit coefficients: the m x m port is assembled by linearity below
        be, bm, bh, bf, km = 0.0, 1.0, 1.0, 1.0, np.ones(N)
    else:
        be, bm, bh = (float(x) for x in plants._coefficients(task, "human", p, shape))
        km, kh = plants._rotation(task, "human", p, shape, st, T)
        km = np.ones(N) if km is None else np.asarray(km, dtype=float).reshape(N)
        kh = 1.0 if kh is None else float(kh)
        bf = bh * kh
    s = float(p["error_scale"]) if direction == "normal" else 0.0
    # tick state xi = [e, v[k-1] .. v[k-d], f_filt?, mu?, w?]; an expression
    # is (coefficients on xi, coefficient on kappa_i-weighted e_held per tick,
    # coefficient on f)
    # the cone's velocity loop turns with the tool: 2-D (real and imaginary
    # parts in the turning frame, symbolic.controller "Frames on the cone")
    rot = task == "rcm" and av is not None
    names = ["f_filt"] * (bff is not None)
    if rot:
        names += ["mu.re", "mu.im"] * (bmv is not None) + ["w.re", "w.im"] + [
            f"v.im[k-{i}]" for i in range(1, d + 1)]
    else:
        names += ["mu"] * (bmv is not None) + ["w"] * (av is not None)
    nt = 1 + d + len(names)
    ix = {nm: 1 + d + i for i, nm in enumerate(names)}

    def expr():
        return [np.zeros(nt), np.zeros(N), 0.0]

    def lin(a, X, b=0.0, Y=None):  # a X + b Y of expressions
        Y = expr() if Y is None else Y
        return [a * X[0] + b * Y[0], a * X[1] + b * Y[1], a * X[2] + b * Y[2]]

    bff = None if bff is None else float(bff)
    bmv = None if bmv is None else float(bmv)
    av = None if av is None else float(av)

    def tick(be, hold, bf):
        """The tick model ``(M, G, H, w)`` with the held-sample coefficients
        ``hold`` (N,) (``beta_m s kappa_m``), ``beta_e`` and the force
        coefficient ``bf`` (linear in the three: the m x m port)."""
        M = np.zeros((nt, nt))
        G = np.zeros((nt, N))
        H = np.zeros(nt)

        def put(row, ex):
            M[row], G[row], H[row] = ex

        y = expr()
        if bff is not None:
            y[0][ix["f_filt"]] = 1.0 - bff
            y[2] = bff
            put(ix["f_filt"], y)
        else:
            y[2] = 1.0
        if rot:  # phases instead of kappa; K_0 applied to the lagged twist
            alpha = float(p["c"] * p["force"]) * T
            ph = alpha * (L * N + np.arange(N))
            vr = [bh * y[0], bm * s * np.cos(ph), bh * y[2]]
            vr[0][0] += be
            vi = [np.zeros(nt), bm * s * np.sin(ph), 0.0]
            parts, keys = [vr, vi], ["mu.re", "mu.im"]
            lines = [list(range(1, d + 1)), [ix[f"v.im[k-{i}]"] for i in range(1, d + 1)]]
        else:
            vs = [bf * y[0], np.asarray(hold, dtype=float), bf * y[2]]
            vs[0][0] += be
            parts, keys, lines = [vs], ["mu"], [list(range(1, d + 1))]
        if bmv is not None:
            new = []
            for key, part in zip(keys, parts):
                mu = lin(bmv, part)
                mu[0][ix[key]] += 1.0 - bmv
                put(ix[key], mu)
                new.append(mu)
            parts = new
        outs = []
        for part, line in zip(parts, lines):
            if d == 0:
                outs.append(part)
                continue
            put(line[0], part)
            for i in range(1, d):
                M[line[i], line[i - 1]] = 1.0
            u = expr()
            u[0][line[-1]] = 1.0
            outs.append(u)
        if rot:
            ur, ui = outs
            wr = lin(math.cos(d * alpha), ur, -math.sin(d * alpha), ui)
            wi = lin(math.sin(d * alpha), ur, math.cos(d * alpha), ui)
            g = 1.0 - av
            xr, xi = lin(av, wr), lin(av, wi)
            xr[0][ix["w.re"]] += g * math.cos(alpha)
            xr[0][ix["w.im"]] -= g * math.sin(alpha)
            xi[0][ix["w.re"]] += g * math.sin(alpha)
            xi[0][ix["w.im"]] += g * math.cos(alpha)
            put(ix["w.re"], xr)
            put(ix["w.im"], xi)
            k0r = math.sin(alpha) / alpha if alpha else 1.0
            k0i = (1.0 - math.cos(alpha)) / alpha if alpha else 0.0
            w = lin(k0r, xr, -k0i, xi)  # the rate of the cone angle, Re(K_0 xi)
        elif av is not None:
            w = lin(av, outs[0])
            w[0][ix["w"]] += 1.0 - av
            put(ix["w"], w)
        else:
            w = outs[0]
        put(0, [T * w[0], T * w[1], T * w[2]])
        M[0, 0] += 1.0
        return M, G, H, w

    M, G, H, w = tick(be, bm * s * km, bf)
    if coupled and direction == "normal":
        return _coupled_port(task, dict(
            c=c, c_tau=c_tau, k_d=k_d, force=force, servo_period=servo_period,
            servo_delay=servo_delay, sensor_period=sensor_period,
            sensor_latency=sensor_latency, error_scale=error_scale, lever_arm=lever_arm,
            force_filter_hz=force_filter_hz, virtual_mass=virtual_mass,
            velocity_bandwidth_hz=velocity_bandwidth_hz), st, T, dt, units, tick, nt, N, L)
    n = nt + L
    S = np.zeros(n)  # picks the held sample from the frame-start state
    S[0 if L == 0 else nt + L - 1] = 1.0
    P = np.zeros((nt, n))
    P[:, :nt] = np.eye(nt)
    Q = np.zeros((nt, N))
    C = np.zeros((N, n))
    Dm = np.zeros((N, N))
    for i in range(N):
        C[i] = w[0] @ P + w[1][i] * S
        Dm[i] = w[0] @ Q
        Dm[i, i] += w[2]
        P = M @ P + np.outer(G[:, i], S)
        Q = M @ Q
        Q[:, i] += H
    A = np.zeros((n, n))
    A[:nt] = P
    B = np.zeros((n, N))
    B[:nt] = Q
    for ell in range(L):  # e[jN] -> register 1, register l -> l + 1
        A[nt + ell, 0 if ell == 0 else nt + ell - 1] = 1.0
    if direction == "preferred":  # no fixture: the tick port, unlifted
        return _tick_port(M, H, w, T, units)
    return HandPort(A, B, C, Dm, float(dt), T, N, units)


def _check_coupled(task, user, **kw):
    """Validate the keywords on a coupled fixture's m x m loop
    (:func:`analysis.coupled.check_plant`)."""
    from .coupled import check_plant

    check_plant(task, user, **kw)


def _coupled_port(task, design, st, T, dt, units, tick, nt, N, L):
    r"""The ``m x m`` hand port of a coupled fixture (issues 13 and 14).

    The scalar port's tick model is linear in its three coefficients (the
    held sample's ``beta_m s kappa_m(i)`` per tick, the force coefficient
    ``beta_h kappa_h``, ``beta_e``), so ``tick`` evaluated at unit
    coefficients gives its parts, and the ``m``-component port is their
    Kronecker assembly with the fixture's coefficient matrices of the loop
    model (:func:`symbolic.fixture_mimo.coefficient_model`, the operator's
    gain and arm removed: the operator is the termination):

    .. math::

        M^{(m)} = I \otimes (M_0 - E_{00}) + e^{T B_e} \otimes E_{00}
                  + \bar B_h \otimes M_f, \quad
        G^{(m)}_i = s \bar B_m(i) \otimes g_i, \quad
        H^{(m)} = I \otimes h_0 + \bar B_h \otimes h_f,

    the output (the hand velocity along the error frame, ``v[k - d]``, an
    ``m``-vector) the same way; ``B_e`` is the kinematic term of the loop
    model (the frame's turn applied to the current error, not a velocity
    the hand feels).  Lifted over the camera frame as the scalar port,
    component by component (inputs and outputs tick-major).
    """
    from scipy.linalg import expm

    from symbolic.fixture_mimo import coefficient_model

    md = coefficient_model(task, "human", **dict(design, human_gain=0.0, human_delay=0.0,
                                                 arm_mass=0.0, arm_damping=0.0,
                                                 arm_stiffness=0.0))
    Be, Bm, Bh = (np.asarray(md[k], dtype=float) for k in ("Be", "Bm", "Bh"))
    s_e = float(md["s"])
    m = Be.shape[-1]
    Pe = expm(T * Be) if np.any(Be) else np.eye(m)
    M0, G0, H0, w0 = tick(0.0, np.zeros(N), 0.0)
    Mf, _, Hf, wf = tick(0.0, np.zeros(N), 1.0)
    Mf, Hf = Mf - M0, Hf - H0
    wf = [wf[0] - w0[0], wf[1] - w0[1], wf[2] - w0[2]]
    E00 = np.zeros((nt, nt))
    E00[0, 0] = 1.0
    eye = np.eye(m)
    Mm = np.kron(eye, M0 - E00) + np.kron(Pe, E00) + np.kron(Bh, Mf)
    Hm = np.kron(eye, H0[:, None]) + np.kron(Bh, Hf[:, None])
    Wx = np.kron(eye, w0[0][None, :]) + np.kron(Bh, wf[0][None, :])
    Wf = w0[2] * eye + wf[2] * Bh
    Gm, Wh = [], []
    for i in range(N):
        unit = np.zeros(N)
        unit[i] = 1.0
        _, Gi, _, wi = tick(0.0, unit, 0.0)
        Gm.append(np.kron(s_e * Bm[i], (Gi[:, i] - G0[:, i])[:, None]))
        Wh.append((wi[1][i] - w0[1][i]) * s_e * Bm[i])
    n = nt + L
    S = np.zeros((m, m * n))
    P = np.zeros((m * nt, m * n))
    for j in range(m):
        S[j, j * n + (0 if L == 0 else nt + L - 1)] = 1.0
        P[j * nt:(j + 1) * nt, j * n:j * n + nt] = np.eye(nt)
    Q = np.zeros((m * nt, m * N))
    C = np.zeros((m * N, m * n))
    Dm = np.zeros((m * N, m * N))
    for i in range(N):
        r = slice(i * m, (i + 1) * m)
        C[r] = Wx @ P + Wh[i] @ S
        Dm[r] = Wx @ Q
        Dm[r, r] += Wf
        P = Mm @ P + Gm[i] @ S
        Q = Mm @ Q
        Q[:, r] += Hm
    A = np.zeros((m * n, m * n))
    B = np.zeros((m * n, m * N))
    for j in range(m):
        A[j * n:j * n + nt] = P[j * nt:(j + 1) * nt]
        B[j * n:j * n + nt] = Q[j * nt:(j + 1) * nt]
        for ell in range(L):
            A[j * n + nt + ell, j * n + (0 if ell == 0 else nt + ell - 1)] = 1.0
    return HandPort(A, B, C, Dm, float(dt), T, N, units, channels=m)


def _tick_port(M, H, w, T, units):
    """The servo-rate port of a tick model without the fixture's input
    (the position ``e`` is dropped: it does not feed back)."""
    keep = np.arange(1, M.shape[0])
    A = M[np.ix_(keep, keep)]
    return HandPort(A, H[keep][:, None], w[0][keep][None, :], np.array([[w[2]]]),
                    T, T, 1, units)


# --------------------------------------------------------------------------
# frequency-domain quantities
# --------------------------------------------------------------------------
def port_response(port, omega):
    """Time-invariant component ``H_0(e^{j omega T})`` of the (periodic)
    port: the response at the input's own frequency ``omega`` (rad/s),
    ``H_0 = (1/N) w^H Y(e^{j omega N T}) w`` with ``w_i = e^{j omega T i}``;
    ``Y`` itself when ``N = 1``.  Shape ``(len(omega),)``, or ``(len(omega),
    m, m)`` for an ``m x m`` port (``w`` acting on each tick's block)."""
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    T, N = port.servo_period, port.ticks
    Y = port.response(omega * T * N)
    w = np.exp(1j * np.outer(omega * T, np.arange(N)))
    m = port.channels
    if m > 1:  # the m x m component: (1/N) sum_il conj(w_i) Y_il w_l
        Yb = Y.reshape(Y.shape[0], N, m, N, m)
        return np.einsum("ki,kialb,kl->kab", w.conj(), Yb, w) / N
    return np.einsum("ki,kij,kj->k", w.conj(), Y, w) / N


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
        The smallest ``b`` with ``He Y + b Y^H Y >= 0`` on the frequency
        grid (bisection; ``max -lambda_min(He Y^{-1})`` = ``max -Re(1/Y)``
        for one input): the operator damping the circle condition needs
        beyond what the port has (<= 0 when ``He Y >= 0``); None when the
        port does not move (``Y = 0``).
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
    controller_scan : dict or None
        With ``scan_controller``: ``force_filter_hz``, ``virtual_mass`` and
        ``velocity_bandwidth_hz``, each ``{"grid": [...], "certified": [...],
        "min"/"max": ...}`` (the other elements at the design's values);
        ``force_filter_hz.min`` is the smallest certified cut-off on the
        grid, ``virtual_mass.max`` the largest certified mass,
        ``velocity_bandwidth_hz.min`` the smallest certified bandwidth (each
        grid value decided exactly; the set between grid values is not, and
        need not be an interval: the lists show it); ``bounds``: the
        boundary next to that value, bisected with the exact test,
        ``(certified, failing)`` to 1e-6 relative (None at a grid end).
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
    method : str
        What decided the criterion: ``"symplectic pencil"`` (exact
        unit-circle crossings of the Popov function, :mod:`analysis.kyp`,
        for the design, its damping margin and every ``k_d`` of the
        ``kd_max`` search), the no-feedthrough identity, or a sampled grid
        where the pencil was singular (then nothing sampled is claimed
        proved; ``proof`` says which part).
    damping_margin_bounds : (float, float) or None
        ``(lo, hi)``: the circle condition is proved at ``hi`` (=
        ``damping_margin``) and fails at a computed frequency for every
        ``b < lo``; None when the margin is sampled.
    kd_max_bounds : (float, float or None) or None
        ``(kd_max, hi)``: the criterion is proved at ``kd_max`` and fails at
        ``hi`` (None: ``kd_max`` is the top of the grid).
    witness_frequency : float or None
        A frequency (rad/s; 0 = the limit at DC) at which ``He Y_b`` has a
        negative eigenvalue at the design (None when the circle condition
        holds).
    kyp : dict or None
        With ``lmi=True``: the KYP LMI's damping margin
        (:func:`analysis.kyp.kyp_damping_margin`), a cross-check.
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
    controller_scan: dict | None = None
    method: str = ""
    damping_margin_bounds: tuple | None = None
    kd_max_bounds: tuple | None = None
    witness_frequency: float | None = None
    kyp: dict | None = None

    def to_dict(self):
        """JSON-ready dict (arrays as lists; complex as ``[re, im]``)."""
        out = {k: getattr(self, k) for k in (
            "task", "user", "direction", "passive", "certified",
            "operator_damping", "damping_margin", "certified_damping",
            "damper_stable", "spectral_radius", "kd_max", "rendered_damping",
            "rendered_stiffness", "fit_frequency", "ticks", "units", "controller_scan",
            "criterion", "proof", "reason", "parameters", "method",
            "damping_margin_bounds", "kd_max_bounds", "witness_frequency", "kyp")}
        out["frequency_response"] = {
            "frequency": self.frequency.tolist(),
            "real": self.response.real.tolist(),
            "imag": self.response.imag.tolist(),
            "lifted_theta": self.lifted_theta.tolist(),
            "passivity_index": self.passivity_index.tolist(),
        }
        return out


def _circle_proved(port, b, theta, grid=True):
    """The circle condition at ``b``: ``(holds, proved, witness, lam)``.

    Decided by the exact crossings of :func:`analysis.kyp.circle_test`
    (``proved``); with ``grid`` also on the sampled grid (a cross-check: a
    grid point below the tolerance is itself a witness).  ``witness`` is a
    lifted angle where the condition fails (None when it holds).  When the
    pencil is singular the grid decides and ``proved`` is False."""
    from . import kyp

    ct = kyp.circle_test(port.A, port.B, port.C, port.D, b)
    lam = None
    if grid or ct is None:
        g_holds, lam = _circle_ok(port, b, theta)
    if ct is None:
        wit = None if g_holds else float(theta[int(np.argmin(lam))])
        return g_holds, False, wit, lam, True
    agrees = (not grid) or ct.holds == g_holds or not ct.holds  # a grid may miss a dip
    if grid and ct.holds and not g_holds:  # the grid found what the pencil missed
        return False, True, float(theta[int(np.argmin(lam))]), lam, False
    return ct.holds, True, ct.witness, lam, agrees


def _check_port(port, b, theta, margin=True, grid=True):
    """The criterion at damping ``b``: a dict with ``certified`` (``Y_b``
    stable and the circle condition), ``proved`` (decided by the pencil),
    ``witness`` (lifted angle where the circle condition fails), ``lam``
    (the grid's ``lambda_min``, or zeros), and with ``margin``:
    ``damping_margin``, ``bounds`` (``lo, hi``: proved at ``hi``, failing
    at every ``b < lo``), ``margin_proved``, ``damper_stable``."""
    zero = not (np.any(port.D) or (np.any(port.B) and np.any(port.C)))
    rho = _io_radius(port.A, port.B, port.C)
    if zero:  # no motion: no power exchanged, stable whatever the operator
        return dict(certified=rho < 1.0, proved=True, witness=None,
                    lam=np.zeros(theta.shape), grid_agrees=True,
                    damping_margin=None, bounds=None,
                    margin_proved=True, damper_stable=True)
    holds, proved, wit, lam, agrees = _circle_proved(port, b, theta, grid=grid)
    if lam is None:
        lam = np.zeros(theta.shape)
    ok = holds and _io_radius(*port.with_damper(b)[:3]) < 1.0
    out = dict(certified=bool(ok), proved=proved, witness=wit, lam=lam,
               grid_agrees=agrees)
    if not margin:
        return out
    from . import kyp

    dm = kyp.damping_margin(port.A, port.B, port.C, port.D)
    if dm is not None:
        m, bounds, mp = float(dm[1]), (float(dm[0]), float(dm[1])), True
    else:  # undecided (a singular pencil): sampled
        m, bounds, mp = float(_damping_margin(port, theta)), None, False
    bb = max(b, m) if np.isfinite(m) else b
    out.update(damping_margin=m, bounds=bounds, margin_proved=mp,
               damper_stable=bool(_io_radius(*port.with_damper(bb)[:3]) < 1.0))
    return out


def _strictly_causal(port):
    return bool(np.all(np.diag(port.D) == 0.0))


def _certified_damping(port, margin, theta):
    """Smallest damping found, at ``max(margin, 0)`` or on a geometric scan
    above it, with ``Y_b`` stable and the circle condition holding (checked
    directly at that damping), or None."""
    if margin is None:
        return 0.0
    if not np.isfinite(margin) or _strictly_causal(port):
        return None
    b0 = max(margin, 0.0)
    for b in np.concatenate([[b0], (b0 * (1 + 1e-9) + 1e-12) * np.geomspace(1.0, 1e4, 41)]):
        if _io_radius(*port.with_damper(b)[:3]) < 1.0 and \
                _circle_proved(port, b, theta)[0]:
            return float(b)
    return None


def passivity(task, user, *, direction="normal", operator_damping=0.0,
              n_freq=1025, kd_grid=40, scan_controller=False, lmi=False, **design):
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
    scan_controller : bool, optional
        Also scan ``force_filter_hz`` (0.1-1000 Hz, 25 values, log),
        ``virtual_mass`` (0.01-100 kg or kg m^2, 25 values, log) and
        ``velocity_bandwidth_hz`` (0.1-1000 Hz) for the criterion (see
        ``controller_scan``).
    lmi : bool, optional
        Also solve the KYP LMI for the damping margin
        (:func:`analysis.kyp.kyp_damping_margin`, cvxpy; a cross-check of
        the pencil's number, in ``kyp``).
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
    chk = _check_port(port, b, theta)
    ok, margin, damper_stable, lam = (chk["certified"], chk["damping_margin"],
                                      chk["damper_stable"], chk["lam"])
    rho = _io_radius(port.A, port.B, port.C)
    passive = _check_port(port, 0.0, theta, margin=False)["certified"] if b > 0 else ok
    cert_b = _certified_damping(port, margin, theta)
    if margin is None:
        reason = "the port does not move (Y = 0: c_tau = 0): no power is exchanged"
    elif _strictly_causal(port):
        reason = ("the port has no feedthrough (servo delay: "
                  f"{round(float(kw.get('servo_delay', 0.0)) / port.servo_period)} tick(s)): "
                  "not positive real for any operator damping (the mean of tr He Y_b "
                  "over the unit circle is tr He Y_b(inf) = 0)")
    elif rho >= 1.0:
        reason = f"the port is unstable with the hand free (spectral radius {rho:.6g})"
    elif ok:
        reason = "positive real" + (f" with the operator damping {b:g}" if b else "")
    else:
        reason = ("the port with the damper is unstable"
                  if chk["witness"] is None else
                  f"He Y + b Y^H Y < 0 at {chk['witness'] / port.dt:.6g} rad/s "
                  f"(damping margin {margin:.6g})")
    # kd_max: the criterion decided by the pencil at every k_d tried
    kd_max = kd_bounds = None
    kd_proved = True
    if not (direction == "preferred" or margin is None or _strictly_causal(port)):
        def holds(kd):
            kk = dict(kw, k_d=float(kd))
            r = _check_port(hand_port(task, user, direction=direction, **kk),
                            b, theta, margin=False, grid=False)
            return r["certified"], r["proved"]
        grid = np.linspace(0.0, 0.999, kd_grid)
        res = [holds(x) for x in grid]
        flags = [f for f, _ in res]
        kd_proved = all(p for _, p in res)
        if any(flags):
            i = max(j for j, f in enumerate(flags) if f)
            lo = grid[i]
            hi = None
            if i + 1 < len(grid):
                hi = grid[i + 1]
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    f, p = holds(mid)
                    kd_proved = kd_proved and p
                    lo, hi = (mid, hi) if f else (lo, mid)
                    if hi - lo <= 1e-9:
                        break
            # the grid cross-check at the reported value
            kk = dict(kw, k_d=float(lo))
            last = _check_port(hand_port(task, user, direction=direction, **kk),
                               b, theta, margin=False)
            if last["certified"]:
                kd_max = float(lo)
                kd_bounds = (float(lo), None if hi is None else float(hi))
            kd_proved = kd_proved and last["proved"]
    elif direction == "preferred" and ok:
        kd_max = 0.999  # k_d does not enter the preferred port
        kd_bounds = (0.999, None)
    # rendered impedance at a low frequency
    T = port.servo_period
    w_fit = 1e-3 / (T * port.ticks)
    H = port_response(port, np.array([w_fit]))[0]
    if port.channels > 1:  # the least over the channels: lambda_min of He Z, He(j w Z)
        if not np.any(H):
            Br = Kr = math.inf
        else:
            Z = np.linalg.inv(H)
            Br = float(np.linalg.eigvalsh(0.5 * (Z + Z.conj().T))[0])
            jZ = 1j * w_fit * Z
            Kr = float(np.linalg.eigvalsh(0.5 * (jZ + jZ.conj().T))[0])
    elif H == 0:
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
            "ticks) with the lifted operator"
            + ("" if port.channels == 1 else
               f"; a coupled fixture's {port.channels} x {port.channels} port along its "
               "error frame (the hand force and velocity vectors): He Y >= 0 as a "
               "matrix (least eigenvalue), the operator an m-port, damping b on every "
               "component; rendered damping and stiffness the least eigenvalues of "
               "He Z and He(j w Z), Z = H_0^-1")))
    if margin is not None and _strictly_causal(port):
        method = ("no feedthrough: proved not positive real for any damping "
                  "(mean-value identity); damping margin: "
                  + ("symplectic pencil" if chk["margin_proved"] else "sampled"))
    elif chk["proved"] and chk["margin_proved"] and kd_proved:
        method = "symplectic pencil"
    else:
        method = "sampled grid where the pencil was singular (see proof)"
    dmb = chk["bounds"]
    proof = (
        "stability: eigenvalues; circle condition: exact unit-circle crossings "
        "of the Popov function (eigenvalues of the symplectic pencil, "
        "analysis.kyp; DC zero of the port deflated), sign checked between "
        "crossings, tolerance lambda_min >= -1e-10 scale"
        + ("" if chk["proved"] else " -- the pencil was singular at this design: "
           f"the circle condition is SAMPLED at {n_freq} frequencies")
        + (f"; damping margin in [{dmb[0]:.10g}, {dmb[1]:.10g}] (proved at the "
           "upper end, a failing frequency below the lower)" if dmb else
           "; damping margin: sampled (singular pencil)")
        + ("; kd_max: the criterion proved at kd_max and failing at the upper "
           f"end of kd_max_bounds, decided at the {kd_grid} grid k_d values and "
           "the bisection points only (not proved between grid points below)"
           if kd_max is not None and direction == "normal" else "")
        + (f"; cross-check: the grid of {n_freq} frequencies agrees" if chk["grid_agrees"]
           else f"; the grid of {n_freq} frequencies found a failing frequency "
           "that the pencil did not: NOT certified")
        + "; no-feedthrough ports: proved non-certifiable (mean-value identity)")
    kyp_out = None
    if lmi and margin is not None:
        from .kyp import kyp_damping_margin

        kyp_out = kyp_damping_margin(port.A, port.B, port.C, port.D)
    witness = chk["witness"]
    params = dict(kw)
    return Passivity(
        task=task, user=user, direction=direction, passive=bool(passive),
        certified=bool(ok), operator_damping=b, damping_margin=margin,
        certified_damping=cert_b, damper_stable=bool(damper_stable),
        spectral_radius=rho, kd_max=kd_max, rendered_damping=Br,
        rendered_stiffness=Kr, fit_frequency=float(w_fit), frequency=freq,
        response=resp, passivity_index=lam[idx], lifted_theta=lifted,
        controller_scan=(_controller_scan(task, user, direction, b, theta, kw)
                         if scan_controller else None),
        ticks=port.ticks, units=port.units, criterion=criterion, proof=proof,
        reason=reason, parameters=params, method=method,
        damping_margin_bounds=dmb, kd_max_bounds=kd_bounds,
        witness_frequency=None if witness is None else float(witness / port.dt),
        kyp=kyp_out)


def _controller_scan(task, user, direction, b, theta, kw):
    """Criterion over log grids of the force filter, the virtual mass and
    the velocity-loop bandwidth."""
    out = {}
    for name, grid, pick in (("force_filter_hz", np.geomspace(0.1, 1000.0, 25), "min"),
                             ("virtual_mass", np.geomspace(0.01, 100.0, 25), "max"),
                             ("velocity_bandwidth_hz", np.geomspace(0.1, 1000.0, 25), "min")):
        flags = []
        for v in grid:
            try:
                port = hand_port(task, user, direction=direction, **dict(kw, **{name: float(v)}))
            except ValueError:  # e.g. the cone's velocity loop along D: refused
                flags.append(False)
                continue
            flags.append(_check_port(port, b, theta, margin=False)["certified"])
        ok = [float(v) for v, f in zip(grid, flags) if f]
        best = (min(ok) if pick == "min" else max(ok)) if ok else None
        out[name] = {"grid": grid.tolist(), "certified": [bool(f) for f in flags],
                     pick: best, "bounds": _scan_bounds(
                         task, user, direction, b, theta, kw, name, grid, flags, pick)}
    return out


def _scan_bounds(task, user, direction, b, theta, kw, name, grid, flags, pick):
    """Bisect (on log) between the extreme certified grid value and its
    failing neighbour: ``(certified end, failing end)`` to 1e-6 relative,
    each decided by the exact test; None when there is no such neighbour."""
    idx = [i for i, f in enumerate(flags) if f]
    if not idx:
        return None
    i = min(idx) if pick == "min" else max(idx)
    j = i - 1 if pick == "min" else i + 1
    if not 0 <= j < len(grid):
        return None
    good, bad = math.log(grid[i]), math.log(grid[j])

    def holds(v):
        try:
            port = hand_port(task, user, direction=direction, **dict(kw, **{name: v}))
        except ValueError:
            return False
        return _check_port(port, b, theta, margin=False, grid=False)["certified"]

    while abs(good - bad) > 1e-6:
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if holds(math.exp(mid)) else (good, mid)
    return (math.exp(good), math.exp(bad))
