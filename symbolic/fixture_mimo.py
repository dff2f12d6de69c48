r"""The ``m x m`` loop of any fixture: coupled error components (issue 14).

:func:`symbolic.fixture_plants.fixture_plant_arrays` gives the scalar loop of
one of ``m`` decoupled copies.  A fixture whose error frame turns (a tube
about a helix) couples the components: the linearisation
(:func:`symbolic.fixture_derive.fixture_linearise`) is

.. math::

    \dot e = B_e e + B_m e_m + B_h f_h \qquad (B_\cdot \in \mathbb{R}^{m
    \times m}),

and the tick model is the shift register of :mod:`symbolic.plants` with an
``m``-vector in every slot (the Kronecker structure): every scalar
structural coefficient (the delay lines' shifts, the servo's ``T``, the
controller's lags) acts on each component alike, ``beta_m`` becomes the
matrix ``B_m`` and ``beta_h`` the matrix ``B_h``.  In numbers, with the
scalar tick model of :func:`symbolic.plants._tick_model` (or
:func:`symbolic.controller.tick_dynamic` with the controller elements)
split into its parts, ``M = M_0 + beta_h M_h`` and ``b = beta_m b_u``
(exactly linear without the integrator's 1):

.. math::

    M^{(m)} = I_m \otimes M_0 + B_h \otimes M_h
              + e^{T B_e} \otimes E_{00}, \qquad
    b^{(m)}_i = B_{m,i} \otimes b_u ,

with ``E_00`` the unit matrix at the true error's slot: ``B_e`` is the
kinematic term (the frame transported along the reference at the nominal
speed, applied to the *current* error, ``e[k+1] = exp(T B_e) e[k] + T
v[k-d]``, the exact flow of ``de/dt = B_e e`` over the tick), not a command
that waits in the servo delay line.  The lifting
over a sensor frame of ``N`` ticks is the scalar one's (``Phi = M^N``,
``Gam = sum_i M^(N-1-i) b_i``); the state is ordered component-major (all
states of component 0, then component 1, ...), so a decoupled fixture
(``B = beta I``) gives the block-diagonal ``I_m \otimes A`` exactly, with
``A`` the scalar plant.

The operator (``user="human"``) applies ``f_h = -K_h e[k - d_h]`` along the
error frame of the tick the force is formed (each component through the
same delay), plus the arm ``-(c_0 e[k] + c_1 e[k-1] + c_2 e[k-2])`` (the same
isotropic impedance on every component); the controller elements
(:mod:`symbolic.controller`) act on every component alike.

The frame's turn between the sample and the application
--------------------------------------------------------
A correction formed from a sample ``A`` ticks old is applied in the frame
of the sample: for ``m = 1`` this is the scalar ``kappa(A)`` of
:func:`symbolic.fixture_derive.fixture_rotation_factor` (the cone, the
circle); for ``m > 1`` on a curve moving at its local speed it is the
per-tick matrix ``bar B_m(A)`` of
:func:`symbolic.fixture_derive.fixture_tick_matrices` (``B_m`` turned by
about ``w T (A + 1/2)`` for a frame turning at ``w`` about the tangent).
Without it (``transport=False``, the static model) a turning frame's
coupling ``B_e`` acts on corrections that in fact turn with it: in the
parallel-transported frame a helix tube's loop is ``m`` copies of the
line's, and the static model's boundary is off by first order in ``w``
times the delay (measured in ``tests/test_fixture_mimo.py``).  Velocity
loop (base-frame twists) and such a turn are not combined (refused).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from . import plants as _plants
from .fixture_derive import (_ARGS, fixture_linearise, fixture_rotation_factor,
                             fixture_tick_matrices)

__all__ = ["fixture_mimo_arrays", "matrix_coefficients", "loop_matrices", "tick_parts",
           "coefficient_model"]

def matrix_coefficients(fixture, user, *, sigma=None):
    """``(B_e, B_m, B_h)`` of a fixture as a numpy function.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    sigma : float, optional
        Reference parameter (default the fixture's ``sigma0``).

    Returns
    -------
    callable
        ``f(c, c_tau, k_d, force, error_scale, human_gain)`` (arrays
        broadcast) returning three arrays of shape ``(..., m, m)`` (1/s;
        ``B_m`` per error unit, ``B_h`` per force unit).  The lambdified
        entries are held on the fixture instance (freed with it; an earlier
        table by ``id(fixture)`` was never emptied) and on disk by the
        fixture's structure (:mod:`symbolic.fixture_cache`).
    """
    from .fixture_cache import cached_derivation

    sig = fixture.sigma0 if sigma is None else float(sigma)
    m = fixture.m

    def build():
        lin = fixture_linearise(fixture, user, sigma=sigma)
        return ({f"{k}:{i}:{j}": sp.lambdify(_ARGS, M[i, j], "numpy")
                 for k, M in (("e", lin.B_e), ("m", lin.B_m), ("h", lin.B_h))
                 for i in range(m) for j in range(m)}, {})
    fns, _, _ = cached_derivation(fixture, user, "matrix_coefficients", build,
                                  sigma=float(sig))
    table = [[[fns[f"{k}:{i}:{j}"] for j in range(m)] for i in range(m)]
             for k in ("e", "m", "h")]

    def coeff(*args):
        args = [np.asarray(a, dtype=float) for a in args]
        shape = np.broadcast_shapes(*(a.shape for a in args))
        out = []
        for F in table:
            B = np.empty(shape + (m, m))
            for i in range(m):
                for j in range(m):
                    B[..., i, j] = F[i][j](*args)
            out.append(B)
        return out
    return coeff


def _tick_matrices(fixture, user):
    """:func:`symbolic.fixture_derive.fixture_tick_matrices` (its sympy part
    cached on the instance and on disk)."""
    return fixture_tick_matrices(fixture, user)


def _kron_blocks(C, M):
    """``C \\otimes M`` over the leading axes: ``C`` (..., m, m), ``M`` (..., a, b)."""
    out = C[..., :, None, :, None] * M[..., None, :, None, :]
    s = out.shape
    return out.reshape(s[:-4] + (s[-4] * s[-3], s[-2] * s[-1]))


def tick_parts(st, T, Kh, human, arm=None, cd=None, c=None, c_tau=None):
    """The scalar tick model split into its linear parts (module docstring):
    ``M = M0 + beta_h Mh`` and ``b = beta_m bu`` without the integrator's 1.

    Parameters
    ----------
    st, T, Kh, human, arm, cd, c, c_tau
        As :func:`loop_matrices`.

    Returns
    -------
    M0, Mh : ndarray, shape (..., nt, nt)
    bu : ndarray, shape (..., nt)
    extra : list of str
        Names of the controller elements' states.
    """
    from .controller import tick_dynamic

    shape = np.shape(Kh)
    z = np.zeros(shape)
    one = np.ones(shape)
    if cd is not None and cd.active:
        def tick(bm_, bh_):
            M, bv, extra = tick_dynamic(st, T, z, bm_, bh_, Kh, human, None, None, arm,
                                        cd, c, c_tau, None, integrator=False)
            return M, bv[..., 0, :], extra
    else:
        def tick(bm_, bh_):
            M, b = _plants._tick_model(st, T, z, bm_, bh_, Kh, human, None, arm,
                                       integrator=False)
            return M, b, []
    M0, _, extra = tick(z, z)
    Mh = tick(z, one)[0] - M0 if (human or arm is not None) else np.zeros_like(M0)
    bu = tick(one, z)[1]
    return M0, Mh, bu, extra


def loop_matrices(st, T, Be, Bm, Bh, Kh, s, human, kind, arm=None, cd=None,
                  c=None, c_tau=None):
    """The ``m x m`` matrices from coefficient matrices (module docstring).

    Parameters
    ----------
    st : symbolic.timing.Structure
    T : float
        Servo period (s).
    Be, Bh : ndarray, shape (..., m, m)
        Kinematic and human coefficient matrices (the human's with its
        per-tick factor applied).
    Bm : ndarray, shape (..., N, m, m)
        The fixture's coefficient matrix of each tick of a frame.
    Kh, s, c, c_tau : ndarray, shape (...)
        Human gain, error scale and (with the controller elements) the
        admittance gains.
    human : bool
    kind : {"closed", "loop"}
    arm : tuple or None
        ``(c0, c1, c2)`` of :func:`symbolic.plants._arm_terms`.
    cd : symbolic.controller.ControllerDynamics or None

    Returns
    -------
    A, B, C, D : ndarray
        ``(..., m n, m n)``, ``(..., m n, m)``, ``(..., m, m n)``, ``(..., m, m)``.
    names : tuple of str
        ``"NAME:j"`` for state ``NAME`` of component ``j`` (component-major).
    """
    shape = Kh.shape
    m = Be.shape[-1]
    N = st.sensor_ticks
    M0, Mh, bu, extra = tick_parts(st, T, Kh, human, arm, cd, c, c_tau)
    nt = M0.shape[-1]
    E00 = np.zeros((nt, nt))
    E00[0, 0] = 1.0
    eye = np.broadcast_to(np.eye(m), shape + (m, m))
    # the kinematic term over the tick, exactly: e -> expm(T B_e) e (a turning
    # frame's pure rotation keeps |e|; I + T B_e would grow it by (w T)^2 / 2)
    from scipy.linalg import expm

    Pe = np.broadcast_to(expm(T * np.asarray(Be)) if np.any(Be) else eye, shape + (m, m))
    Mbig = (_kron_blocks(eye, M0) + _kron_blocks(Bh, Mh)
            + _kron_blocks(Pe, np.broadcast_to(E00, shape + (nt, nt))))
    bcol = bu[..., :, None]  # (..., nt, 1)
    bticks = [_kron_blocks(Bm[..., i, :, :], bcol) for i in range(N)]
    Phi = Mbig if N == 1 else np.linalg.matrix_power(Mbig, N)
    Gam = bticks[0]
    for i in range(1, N):
        Gam = Mbig @ Gam + bticks[i]
    fl = st.frame_line
    n = nt + fl
    A = np.zeros(shape + (m * n, m * n))
    Bx = np.zeros(shape + (m * n, m))
    Cy = np.zeros(shape + (m, m * n))
    sidx = st.sensor_index if st.merged else nt + st.latency_frames - 1
    for j in range(m):
        rj = slice(j * n, j * n + nt)
        for l in range(m):
            A[..., rj, l * n:l * n + nt] = Phi[..., j * nt:(j + 1) * nt, l * nt:(l + 1) * nt]
        for ell in range(1, fl + 1):
            A[..., j * n + nt + ell - 1, j * n + (0 if ell == 1 else nt + ell - 2)] = 1.0
        Bx[..., rj, :] = Gam[..., j * nt:(j + 1) * nt, :]
        Cy[..., j, j * n + sidx] = s
    if kind == "loop":
        B, C = Bx, -Cy
    else:
        A = A + Bx @ Cy
        B, C = -Bx, Cy
    base = list(st.state_names())
    nt0 = st.n_tick
    one_names = base[:nt0] + list(extra) + base[nt0:]
    names = tuple(f"{nm}:{j}" for j in range(m) for nm in one_names)
    return A, B, C, np.zeros(shape + (m, m)), names


def _refuse_turning_velocity_loop(fixture, cd):
    """The velocity loop acts on base-frame twists: with a frame that turns
    per tick its state turns too (the cone's 2-D treatment in
    :mod:`symbolic.controller`), which is not generic; the force filter and
    the virtual mass act in the turning frame and commute with it."""
    if cd.velocity_bandwidth_hz is not None:
        raise ValueError(
            f"fixture {fixture.name!r} has an error frame that turns per tick "
            "(rotation factors): velocity_bandwidth_hz is not available with it "
            "(allowed: None; the paper's cone has it in symbolic.plants.plant_arrays)")


def coefficient_model(fixture, user, *, c, c_tau, k_d, force, servo_period,
                      servo_delay=0.0, sensor_period=None, sensor_latency=0.0,
                      human_gain=0.0, human_delay=0.0, error_scale=1.0, arm_mass=0.0,
                      arm_damping=0.0, arm_stiffness=0.0, lever_arm=0.1,
                      force_filter_hz=None, virtual_mass=0.0, velocity_bandwidth_hz=None,
                      sigma=None, transport=True):
    """The parts :func:`fixture_mimo_arrays` assembles: the validated
    keywords, the timing structure and the coefficient matrices.

    Parameters
    ----------
    As :func:`fixture_mimo_arrays` (without ``kind``).

    Returns
    -------
    dict
        ``p`` (validated keywords), ``shape``, ``st``
        (:class:`symbolic.timing.Structure`), ``T`` (s), ``dt`` (frame
        period, s), ``Be`` ``(..., m, m)`` (the kinematic term, 1/s),
        ``Bm`` ``(..., N, m, m)`` (the fixture's term at each tick of a
        frame, with the frame's turn), ``Bh`` ``(..., m, m)`` (the human's),
        ``Kh``, ``s`` (arrays of ``shape``), ``arm`` (the arm's backward
        difference terms or None), ``cd`` (the controller elements) and
        ``family`` (``"rcm"`` or ``"path"``).
    """
    from .controller import controller_dynamics
    from .fixture_plants import unit_family

    fam = unit_family(fixture)
    arm = _plants._arm_terms(fam, user, arm_mass, arm_damping, arm_stiffness,
                             lever_arm, servo_period)
    p, shape, st, T, dt = _plants._validate(
        fam, user, c, c_tau, k_d, force, human_gain, error_scale, servo_period,
        servo_delay, sensor_period, sensor_latency, human_delay, arm=arm is not None)
    cd = controller_dynamics(force_filter_hz, virtual_mass, velocity_bandwidth_hz,
                             task=fam)
    args = tuple(p[k] for k in ("c", "c_tau", "k_d", "force", "error_scale", "human_gain"))
    Be, Bm, Bh = (np.broadcast_to(B, shape + B.shape[-2:])
                  for B in matrix_coefficients(fixture, user, sigma=sigma)(*args))
    N = st.sensor_ticks
    Bm_t = np.broadcast_to(Bm[..., None, :, :], shape + (N,) + Bm.shape[-2:])
    if fixture.m == 1 and sigma is None:
        rot_m = fixture_rotation_factor(fixture, user, "m")
        if rot_m is not None:
            _refuse_turning_velocity_loop(fixture, cd)
            d, L = st.servo_delay_ticks, st.latency_frames
            age = d + L * N + np.arange(N)
            km = np.asarray(rot_m(*(a[..., None] for a in args), T, age), dtype=float)
            Bm_t = Bm_t * np.broadcast_to(km, shape + (N,))[..., None, None]
            if user == "human":
                rot_h = fixture_rotation_factor(fixture, user, "h")
                if rot_h is not None:
                    kh = np.asarray(rot_h(*args, T, float(d)), dtype=float)
                    Bh = Bh * np.broadcast_to(kh, shape)[..., None, None]
    elif fixture.m > 1 and transport and sigma is None:
        tm = _tick_matrices(fixture, user)
        if tm is not None:
            if cd.velocity_bandwidth_hz is not None:
                _refuse_turning_velocity_loop(fixture, cd)
            d, L = st.servo_delay_ticks, st.latency_frames
            age = d + L * N + np.arange(N)
            Bm_t = tm(*(a[..., None] for a in args), T, age, "m")
            Be = tm(*args, T, 0.0, "e")
            if user == "human":
                Bh = tm(*args, T, float(d), "h")
    Kh = np.broadcast_to(p["human_gain"], shape)
    s = np.broadcast_to(p["error_scale"], shape)
    return dict(p=p, shape=shape, st=st, T=T, dt=dt, Be=Be, Bm=Bm_t, Bh=Bh, Kh=Kh, s=s,
                arm=arm, cd=cd, family=fam)


def fixture_mimo_arrays(fixture, user, *, kind="closed", c, c_tau, k_d, force,
                        servo_period, servo_delay=0.0, sensor_period=None,
                        sensor_latency=0.0, human_gain=0.0, human_delay=0.0,
                        error_scale=1.0, arm_mass=0.0, arm_damping=0.0,
                        arm_stiffness=0.0, lever_arm=0.1, force_filter_hz=None,
                        virtual_mass=0.0, velocity_bandwidth_hz=None, sigma=None,
                        transport=True):
    """The ``m``-input ``m``-output loop of any fixture (module docstring).

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    kind : {"closed", "loop"}
        Closed loop (input ``r``, the reference offset of each component;
        output ``e_m``) or the loop broken at the fixture's error input
        (input ``x``, output ``-e_m``), as :func:`symbolic.plants.plant_arrays`.
    c, c_tau, k_d, force, servo_period, servo_delay, sensor_period, sensor_latency
        As :func:`symbolic.plants.plant_arrays` (arrays broadcast).
    human_gain, human_delay, error_scale, arm_mass, arm_damping, arm_stiffness, lever_arm
        As :func:`symbolic.plants.plant_arrays`, for every component.
    force_filter_hz, virtual_mass, velocity_bandwidth_hz
        The controller elements of :func:`symbolic.plants.plant_arrays`,
        acting on every component alike; ``velocity_bandwidth_hz`` is refused
        with a per-tick frame turn (``m = 1`` fixtures with rotation factors:
        :func:`symbolic.plants.plant_arrays` has it for the paper's cone).
    sigma : float, optional
        Reference parameter of the linearisation (default ``sigma0``); a
        value other than None gives the static (frozen) model there.
    transport : bool, optional
        For ``m > 1`` with a moving reference (a curve: its local speed
        :func:`symbolic.fixture_derive.local_sigma_rate`), the per-tick
        matrices of :func:`symbolic.fixture_derive.fixture_tick_matrices`
        (the frame's turn between the sample and the application; default).
        False: the static ``B_e, B_m, B_h`` (module docstring; its coupling
        is first order wrong in the turn over the delays).

    Returns
    -------
    PlantArrays
        ``A`` ``(..., m n, m n)``, ``B`` ``(..., m n, m)``, ``C``
        ``(..., m, m n)``, ``D`` ``(..., m, m)``; states ``"NAME:j"``.

    Raises
    ------
    ValueError
        As :func:`symbolic.plants.plant_arrays`, naming the argument.

    Examples
    --------
    A point (``m = 3``), perfect user, no delays: ``A = (1 - T a) I_3``.

    >>> from models.fixtures import Point
    >>> pa = fixture_mimo_arrays(Point(), "perfect", c=0.004, c_tau=0.3, k_d=0.5,
    ...                          force=2.0, servo_period=1/300, error_scale=22360.68)
    >>> pa.A.round(6).tolist()
    [[0.582601, 0.0, 0.0], [0.0, 0.582601, 0.0], [0.0, 0.0, 0.582601]]
    """
    if kind not in _plants._KINDS:
        raise ValueError(f"kind={kind!r} is not one of {_plants._KINDS}")
    md = coefficient_model(
        fixture, user, c=c, c_tau=c_tau, k_d=k_d, force=force, servo_period=servo_period,
        servo_delay=servo_delay, sensor_period=sensor_period, sensor_latency=sensor_latency,
        human_gain=human_gain, human_delay=human_delay, error_scale=error_scale,
        arm_mass=arm_mass, arm_damping=arm_damping, arm_stiffness=arm_stiffness,
        lever_arm=lever_arm, force_filter_hz=force_filter_hz, virtual_mass=virtual_mass,
        velocity_bandwidth_hz=velocity_bandwidth_hz, sigma=sigma, transport=transport)
    p, shape, st, T, dt = md["p"], md["shape"], md["st"], md["T"], md["dt"]
    Be, Bm_t, Bh, Kh, s = md["Be"], md["Bm"], md["Bh"], md["Kh"], md["s"]
    arm, cd, fam = md["arm"], md["cd"], md["family"]
    with np.errstate(over="ignore", invalid="ignore"):
        A, B, C, D, names = loop_matrices(
            st, T, Be, Bm_t, Bh, Kh, s, user == "human", kind, arm, cd,
            np.broadcast_to(p["c"], shape), np.broadcast_to(p["c_tau"], shape))
    _plants._check_magnitude(fam, user, (A, B, C), p, dict(
        arm_mass=arm_mass, arm_damping=arm_damping, arm_stiffness=arm_stiffness))
    return _plants.PlantArrays(A, B, C, D, dt, names, st.as_dict(), kind)
