r"""The fixture as felt at the operator's hand: the port (issue 13).

:func:`hand_port` builds the discrete-time port from the hand force to the
hand velocity with the fixture loop closed inside (section "The port" of
:mod:`analysis.passivity`): tick model, lifted to the frame rate when the
camera frame holds several ticks, ``m x m`` for a coupled fixture; the
result is a :class:`HandPort`.  :func:`port_response` evaluates it on the
unit circle.  Whether the port is positive real is decided in
:mod:`analysis.passivity`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["HandPort", "hand_port", "port_response"]


_DIRECTIONS = ("normal", "preferred")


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
