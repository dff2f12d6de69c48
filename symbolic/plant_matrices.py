"""The linearised plant as vectorised numpy arrays: the shift-register tick
model, its lift to the frame rate, :class:`PlantArrays`, :func:`plant_arrays`,
:func:`loop_gains` and :func:`rotation_factors`.

Part of :mod:`symbolic.plants` (its module docstring describes the canonical
model, the inputs, outputs and signs); the names are re-exported there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .plant_inputs import (
    _KINDS,
    _arm_terms,
    _as_task,
    _coefficients,
    _family,
    _label,
    _rotation,
    _validate,
)

__all__ = ["ENTRY_MAX", "PlantArrays", "loop_gains", "plant_arrays", "rotation_factors"]


#: Largest magnitude of an entry of the assembled matrices: the square root
#: of the float range (1.8e308).  Eigenvalue, SVD and norm computations
#: square the entries (LAPACK's scaling does not rescue an infinite one), so
#: a loop whose per-tick gains lift past it cannot be analysed in floating
#: point.  On the path with the camera's 10 ticks per frame the lifted
#: matrix holds the 10th power of the per-tick gain: the bound refuses, e.g.,
#: ``arm_stiffness`` above about 1e20 N/m (10 orders above a human arm's
#: 0.1-1 kN/m) and ``force`` above about 1e19 N.
ENTRY_MAX = 1e150


@dataclass(frozen=True)
class PlantArrays:
    """Stacked state-space matrices of the linearised fixture loop.

    Attributes
    ----------
    A : ndarray, shape (..., n, n)
        State matrix (per tick, or per frame when lifted).
    B : ndarray, shape (..., n, 1)
        Input matrix (input ``r`` for ``kind="closed"``, ``x`` for
        ``kind="loop"``; error units).
    C : ndarray, shape (..., 1, n)
        Output matrix (``e_m``, or ``-e_m`` for ``kind="loop"``).
    D : ndarray, shape (..., 1, 1)
        Feedthrough (zero).
    dt : float
        Sampling time (s): ``servo_period``, or ``sensor_period`` when
        ``N > 1`` (lifted).
    state_names : tuple of str
        State names in order (see :mod:`symbolic.timing`).
    structure : dict
        ``servo_delay_ticks``, ``sensor_ticks``, ``latency_frames``,
        ``human_delay_ticks``.
    kind : str
        ``"closed"`` or ``"loop"``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    state_names: tuple
    structure: dict = field(default_factory=dict)
    kind: str = "closed"

    @property
    def shape(self):
        """Leading (parameter) shape ``...``."""
        return self.A.shape[:-2]

    @property
    def n_states(self):
        """Number of states ``n``."""
        return self.A.shape[-1]


def _tick_model(st, T, be, bm, bh, Kh, human, kh=None, arm=None, *,
                integrator=True):
    """The per-tick matrices ``(M, b)`` of :func:`_assemble` before the
    frame lifting: ``z[k+1] = M z[k] + b x`` over the tick states.

    ``integrator=False`` leaves out the 1 of ``e[k+1] = e[k] + ...`` at
    ``M[..., 0, 0]``, so that ``M`` is linear in ``(be, bh)`` and ``b`` in
    ``bm`` (the m x m assembly of :mod:`symbolic.fixture_mimo` builds its
    Kronecker blocks from these parts).
    """
    shape = bm.shape
    d = st.servo_delay_ticks
    nt = st.n_tick
    # velocity command row: v = be e + kappa_i bm x - kappa_h bh Kh e[k - d_h]
    vrow = np.zeros(shape + (nt,))
    vrow[..., 0] = be
    if human:
        vrow[..., st.human_index] -= bh * Kh if kh is None else bh * Kh * kh
    if arm is not None:  # v += beta_h f_a, f_a = -(c0 e + c1 e[k-1] + c2 e[k-2])
        ba = bh if kh is None else bh * kh
        for col, coef in zip((0, d + 1, d + 2), arm):
            vrow[..., col] -= ba * coef
    M = np.zeros(shape + (nt, nt))
    b = np.zeros(shape + (nt,))
    if d == 0:
        M[..., 0, :] = T * vrow
        if integrator:
            M[..., 0, 0] += 1.0
        b[..., 0] = T * bm
    else:
        if integrator:
            M[..., 0, 0] = 1.0
        M[..., 0, d] = T  # e[k+1] = e[k] + T v[k-d]
        M[..., 1, :] = vrow
        b[..., 1] = bm
        for i in range(2, d + 1):
            M[..., i, i - 1] = 1.0
    _error_line(M, d, st.error_line)
    return M, b


def _error_line(M, d, m):
    """Fill the human's error line into the tick matrices ``M`` (in place):
    ``m`` states after the ``d`` command states hold ``e[k-1] .. e[k-m]``
    (state ``d + 1`` takes ``e[k]``, each next one the one before)."""
    if m:
        M[..., d + 1, 0] = 1.0
        for i in range(2, m + 1):
            M[..., d + i, d + i - 1] = 1.0


def _frame_model(Phi, Gam, s, shape, nt, frame_line, sensor_index, kind):
    """The frame-rate state space of a tick model lifted over the frame.

    Parameters
    ----------
    Phi, Gam : numpy.ndarray
        The lifted tick block, ``shape + (nt, nt)``, and its input column,
        ``shape + (nt,)``.
    s : numpy.ndarray
        Error scale of the measurement (error units per m or rad).
    shape : tuple of int
        Broadcast shape of the coefficient arrays.
    nt, frame_line : int
        Tick states; frame-line states after them (the error of frames
        ``j - 1 .. j - frame_line``, the camera's latency).
    sensor_index : int
        The state the camera reads.
    kind : {"closed", "loop"}
        The closed loop (input a reference offset, output ``e_m``) or the
        loop broken at the fixture's error input (output ``-e_m``).

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, C, D)``: ``shape + (n, n)``, ``(n, 1)``, ``(1, n)`` and
        ``(1, 1)``, ``n = nt + frame_line``.
    """
    n = nt + frame_line
    A = np.zeros(shape + (n, n))
    A[..., :nt, :nt] = Phi
    for ell in range(1, frame_line + 1):
        A[..., nt + ell - 1, 0 if ell == 1 else nt + ell - 2] = 1.0
    Bx = np.zeros(shape + (n,))
    Bx[..., :nt] = Gam
    Cy = np.zeros(shape + (n,))
    Cy[..., sensor_index] = s
    if kind == "loop":
        B, C = Bx, -Cy
    else:
        A = A + Bx[..., :, None] * Cy[..., None, :]
        B, C = -Bx, Cy
    return A, B[..., :, None], C[..., None, :], np.zeros(shape + (1, 1))


def _assemble(st, T, be, bm, bh, Kh, s, human, kind, km=None, kh=None,
              arm=None):
    """Shift-register matrices (numpy) for coefficient arrays of one shape.

    ``km`` (``shape + (N,)``) and ``kh`` (``shape``) are the per-tick
    rotation factors of the fixture and human terms, or None (all 1).
    ``arm``: the ``(c0, c1, c2)`` of :func:`_arm_terms` (the arm's force,
    like the human's, enters through ``beta_h`` with the factor ``kh``:
    it acts along the current error direction, ``d`` ticks before it is
    applied), or None.
    """
    shape = bm.shape
    N, nt = st.sensor_ticks, st.n_tick
    M, b = _tick_model(st, T, be, bm, bh, Kh, human, kh, arm)
    if N == 1:
        Phi, Gam = M, (b if km is None else b * km[..., 0:1])
    elif km is None:
        aug = np.zeros(shape + (nt + 1, nt + 1))
        aug[..., :nt, :nt] = M
        aug[..., :nt, nt] = b
        aug[..., nt, nt] = 1.0
        P = np.linalg.matrix_power(aug, N)
        Phi, Gam = P[..., :nt, :nt], P[..., :nt, nt]
    else:
        # tick i of the frame adds km_i b x: Gam = sum_i M^(N-1-i) km_i b
        # (Horner; einsum is the faster batched mat-vec for small blocks)
        Phi = np.linalg.matrix_power(M, N)
        Gam = b * km[..., 0:1]
        for i in range(1, N):
            if nt <= 8:
                MG = np.einsum("...ij,...j->...i", M, Gam)
            else:
                MG = (M @ Gam[..., None])[..., 0]
            Gam = MG + b * km[..., i:i + 1]
    return _frame_model(Phi, Gam, s, shape, nt, st.frame_line, st.sensor_index, kind)


def _largest(arrays):
    """Largest magnitude in the arrays (inf if any entry is not finite).

    One pass over ``|a|`` (its maximum is NaN or inf exactly when an entry
    is not finite; ``max |a| = max(max a, -min a)`` exactly)."""
    big = 0.0
    for a in arrays:
        if a.size:
            m = float(np.abs(a).max())
            if not math.isfinite(m):
                return math.inf
            if m > big:
                big = m
    return big


#: State names by timing structure (:meth:`symbolic.timing.Structure.state_names`,
#: a tuple of str; a Structure is frozen and hashable).
_NAMES = {}


def _state_names(st):
    try:
        return _NAMES[st]
    except KeyError:
        if len(_NAMES) >= 4096:
            _NAMES.clear()
        names = _NAMES[st] = st.state_names()
        return names


def _check_magnitude(task, user, arrays, p, arm):
    """ValueError naming the keyword that lifts the matrices past
    :data:`ENTRY_MAX` (the one farthest above its paper value)."""
    big = _largest(arrays)
    if big <= ENTRY_MAX:
        return
    from models.params import paper_design
    from models.users import ARM_VAN_BEEK_2015

    fam = _family(task)
    ref = paper_design(fam, user)
    ref.update(zip(("arm_mass", "arm_damping", "arm_stiffness"), ARM_VAN_BEEK_2015))
    units = {"c": "m/(N s)" if fam == "path" else "rad/(N m s)",
             "force": "N" if fam == "path" else "N m",
             "error_scale": "per m" if fam == "path" else "per rad",
             "human_gain": "N/m" if fam == "path" else "N m/rad",
             "k_d": "", "arm_mass": "kg", "arm_damping": "N s/m",
             "arm_stiffness": "N/m"}
    values = {k: float(np.max(p[k])) for k in ("c", "force", "error_scale",
                                                "human_gain", "k_d")}
    values.update({k: float(v) for k, v in arm.items()})

    def excess(k):
        v, r = values[k], ref[k]
        if k == "k_d":  # through g = k_d / (1 - k_d)
            v, r = v / (1.0 - v), r / (1.0 - r)
        return math.log10(v / r) if v > 0 and r > 0 else -math.inf

    name = max(values, key=excess)
    unit = f" {units[name]}" if units[name] else ""
    raise ValueError(
        f"{name}={values[name]:g}{unit} makes the loop matrices overflow (an "
        f"entry of {big:.3g}; allowed: at most {ENTRY_MAX:g}, the square root "
        f"of the float range, symbolic.plants.ENTRY_MAX): the per-tick loop "
        f"gains T c (1 - c_tau) F s g, T c c_tau K_h and T c c_tau (M/T^2 + "
        f"B/T + K), raised to the ticks per frame, must stay below it"
    )


def plant_arrays(task, user, *, kind="closed", c, c_tau, k_d, force,
                 servo_period, servo_delay=0.0, sensor_period=None,
                 sensor_latency=0.0, human_gain=0.0, human_delay=0.0,
                 error_scale=1.0, arm_mass=0.0, arm_damping=0.0,
                 arm_stiffness=0.0, lever_arm=0.1, force_filter_hz=None,
                 virtual_mass=0.0, velocity_bandwidth_hz=None):
    """Stacked matrices of the linearised loop for arrays of parameters.

    Pure numpy on stacked arrays (no loop over parameter points); the
    coefficients are the lambdified sympy linearisation.

    Parameters
    ----------
    task : {"rcm", "path"} or models.fixtures.Fixture
        The paper's cone or path (their own derivation, ``symbolic.derive``),
        or a fixture: an instance, a built-in name (``"circle"``) or
        ``"module:attribute"`` (the generic derivation,
        :mod:`symbolic.fixture_plants`: one of its ``m`` decoupled copies; a
        coupled fixture is refused, its ``m x m`` loop is
        :func:`symbolic.fixture_mimo.fixture_mimo_arrays`; the velocity loop
        is refused on a fixture whose error frame turns).  Units follow the
        fixture's family (rotation as the cone, translation as the path).
    user : {"perfect", "human"}
    kind : {"closed", "loop"}
        Closed loop (input ``r``, output ``e_m``) or the fixture loop broken
        at the fixture's error input (input ``x``, output ``-e_m``).
    c : float or array_like
        Admittance gain > 0 (m/(N s); rad/(N m s) for the cone).
    c_tau : float or array_like
        Non-preferred compliance ratio in [0, 1].
    k_d : float or array_like
        Closed-loop gain of eq. (11) in [0, 1).
    force : float or array_like
        Nominal user force > 0 (N; torque in N m for the cone).
    servo_period : float
        Servo period ``T`` > 0 (s).
    servo_delay : float, optional
        Servo delay (s), whole ticks.
    sensor_period : float, optional
        Sensor frame period (s), whole ticks; default ``servo_period``.
    sensor_latency : float, optional
        Sensor latency (s), whole frames.
    human_gain : float or array_like, optional
        Human corrective gain ``K_h >= 0`` (N/m; N m/rad for the cone);
        must be 0 for ``user="perfect"``.
    human_delay : float, optional
        Human visuomotor delay (s), whole ticks; 0 for ``user="perfect"``.
    error_scale : float or array_like, optional
        Measured-error unit per metre (per radian for the cone), > 0.
    arm_mass, arm_damping, arm_stiffness : float, optional
        The operator's passive arm impedance along the error direction (kg,
        N s/m, N/m; scalars >= 0, default 0: off; ``user="human"`` only), as
        :class:`models.users.HumanModel`: the force ``-r^2 (M e'' + B e' +
        K e)`` from backward differences of the true error at the servo
        rate, through the same admittance as the operator's corrective
        force.  Ranges 0.5-3 kg, 2-50 N s/m, 0.1-1 kN/m; one fit is
        ``models.users.ARM_VAN_BEEK_2015``.  Small-signal only: the
        simulator obeys this model tick by tick at small errors (one-step
        residual < 1e-9 relative, growth per tick = ln of the spectral
        radius; ``tests/test_arm_amplitude.py``), but the mass term
        ``M/T^2`` (9e4 N/m at 1 kg, ``T`` = 1/300 s) makes the normal
        force of the first correction ~0.5 N per 1e-5 m of initial error
        (measured at 1e-5 m, k_d 0.55) against the 2 N push, where eq. (11)
        (its ``||f||`` and the projection on ``D_g``) is not linear.
        Measured (canonical path, camera every tick, one tick latency, 3 s
        runs): at 1 kg, 50 N s/m, 100 N/m the linear set is ``[0, 0.657)``
        yet initial errors from 1.0e-4 m (k_d 0.45-0.61) or 1.8e-4 m (k_d
        0.3) diverge while 1e-5 m decays; at 0.5 kg from 3-6e-4 m; without
        an arm none diverges up to 1e-3 m.  A stable result with an arm is
        local (small-signal) asymptotic stability; the basin shrinks with
        the mass.  Mechanism: at an error ``e`` eq. (11)'s ``D_g`` turns
        towards the normal by ``phi``, ``tan phi = g s e`` (45 deg at 3.7e-5
        m for k_d 0.55), so the arm's normal force is rendered with the
        compliance ``c (c_tau + (1 - c_tau) sin^2 phi)``, not ``c c_tau``;
        the arm's own loop (``k_d = 0``) is unstable above ``c_tau`` 0.48 at
        1 kg, 50 N s/m, 100 N/m (0.90 at 0.5 kg).  With the normal force
        rendered at ``c c_tau`` the 1 kg arm decays from 1e-3 m (same test
        file).
    lever_arm : float, optional
        Cone: distance from the remote centre to the hand (m, > 0, default
        0.1), the ``r`` above; unused on the path (``r = 1``).
    force_filter_hz : None or float or array_like, optional
        First-order low-pass on the sensed force, cut-off ``f_c > 0`` (Hz),
        exact zero-order hold ``y[k] = y[k-1] + (1 - exp(-2 pi f_c T))
        (f[k] - y[k-1])`` on the operator's and the arm's force, in the
        frame that turns with the tool (cone).  None (default): no filter.
    virtual_mass : float or array_like, optional
        Rendered mass ``m_v >= 0`` of the admittance (kg; kg m^2 on the
        cone): ``m_v dv/dt + v/c_dir = f`` along each direction of eq. (8);
        the normal velocity then lags the massless law's with time constant
        ``m_v c c_tau``.  0 (default): the paper's pure admittance.
    velocity_bandwidth_hz : None or float or array_like, optional
        The robot's velocity loop, a first-order lag of bandwidth ``f_v > 0``
        (Hz; time constant ``1/(2 pi f_v)``) from the delayed command to the
        motion, on base-frame twists (a 2-D state turning with the reference
        on the cone).  None (default): ideal.  The three elements are
        documented in :mod:`symbolic.controller` and DERIVATION.md section
        13; with any of them the model has extra states after the tick
        states (``state_names``).

    Returns
    -------
    PlantArrays
        Matrices with leading shape the broadcast shape of the array
        parameters.

    Raises
    ------
    ValueError
        For values outside their ranges, non-whole delays or periods,
        array-valued timing keywords, or human keywords with the perfect
        user; the message names the argument.
    TypeError
        For unknown keyword arguments.

    Examples
    --------
    Perfect user, no delays: ``e[k+1] = (1 - T a) e[k]``.

    >>> import numpy as np
    >>> pa = plant_arrays("path", "perfect", c=0.004, c_tau=0.3,
    ...                   k_d=np.array([0.1, 0.5]), force=2.0,
    ...                   servo_period=1/300, error_scale=22360.68)
    >>> pa.A.shape, pa.state_names
    ((2, 1, 1), ('e',))
    >>> np.round(pa.A[:, 0, 0], 6)
    array([0.953622, 0.582601])
    """
    if kind not in _KINDS:
        raise ValueError(f"kind={kind!r} is not one of {_KINDS}")
    task = _as_task(task)
    arm = _arm_terms(task, user, arm_mass, arm_damping, arm_stiffness,
                     lever_arm, servo_period)
    p, shape, st, T, dt = _validate(
        task, user, c, c_tau, k_d, force, human_gain, error_scale,
        servo_period, servo_delay, sensor_period, sensor_latency, human_delay,
        arm=arm is not None)
    be, bm, bh = _coefficients(task, user, p, shape)
    km, kh = _rotation(task, user, p, shape, st, T)
    Kh = np.broadcast_to(p["human_gain"], shape)
    s = np.broadcast_to(p["error_scale"], shape)
    from .controller import assemble_dynamic, controller_dynamics

    cd = controller_dynamics(force_filter_hz, virtual_mass,
                             velocity_bandwidth_hz, task=_family(task))
    if cd.velocity_bandwidth_hz is not None and not isinstance(task, str) \
            and km is not None:
        raise ValueError(
            f"velocity_bandwidth_hz={velocity_bandwidth_hz!r} is not available for "
            f"task={_label(task)!r} ({task!r}): its error frame turns per tick (the "
            f"velocity loop's base-frame state would turn with it, which is derived for "
            f"the paper's cone only); allowed: None (force_filter_hz and virtual_mass "
            f"act in the turning frame and are available)")
    alpha = None
    if task == "rcm" and cd.active:  # the turn per tick of the reference
        alpha = np.broadcast_to(p["c"] * p["force"] * T, shape)
    names = _state_names(st)
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        if not cd.active:  # today's model, bitwise
            A, B, C, D = _assemble(st, T, be, bm, bh, Kh, s, user == "human",
                                   kind, km, kh, arm)
        else:
            A, B, C, D, names = assemble_dynamic(
                st, T, be, bm, bh, Kh, s, user == "human", kind, km, kh, arm,
                cd, np.broadcast_to(p["c"], shape),
                np.broadcast_to(p["c_tau"], shape), alpha)
    _check_magnitude(task, user, (A, B, C), p, dict(
        arm_mass=arm_mass, arm_damping=arm_damping, arm_stiffness=arm_stiffness))
    return PlantArrays(A, B, C, D, dt, names, st.as_dict(), kind)


def loop_gains(task, user, *, c, c_tau, k_d, force, human_gain=0.0,
               error_scale=1.0):
    """Fixture and human loop gains ``(a, h)`` (1/s) of the linearisation.

    ``a = -s beta_m`` and ``h = K_h beta_h`` evaluated from the lambdified
    sympy derivation; the derivation gives
    ``a = c (1 - c_tau) F s k_d / (1 - k_d)`` and ``h = c c_tau K_h``.
    These are the static gains; on the cone the plant multiplies them per
    tick by the factors of :func:`rotation_factors`.

    Parameters
    ----------
    task, user, c, c_tau, k_d, force, human_gain, error_scale
        As for :func:`plant_arrays` (arrays broadcast).

    Returns
    -------
    a, h : ndarray
        Loop gains (1/s), of the broadcast shape.

    Examples
    --------
    >>> a, h = loop_gains("path", "human", c=0.004, c_tau=0.3, k_d=0.08,
    ...                   force=2.0, human_gain=300.0, error_scale=22360.68)
    >>> round(float(a), 4), round(float(h), 4)
    (10.8887, 0.36)
    """
    task = _as_task(task)
    p, shape, _, _, _ = _validate(task, user, c, c_tau, k_d, force,
                                  human_gain, error_scale, 1.0, 0.0, None,
                                  0.0, 0.0)
    _, bm, bh = _coefficients(task, user, p, shape)
    return -p["error_scale"] * bm, np.broadcast_to(p["human_gain"], shape) * bh


def rotation_factors(task, user, *, c, c_tau, k_d, force, servo_period,
                     servo_delay=0.0, sensor_period=None, sensor_latency=0.0,
                     human_gain=0.0, human_delay=0.0, error_scale=1.0):
    r"""Per-tick factors of the rotating error frame (cone; 1 for the path).

    The cone's error vector (eq. 16) is measured at the tool's azimuth at
    the sample; the correction it commands acts ``age`` ticks later, when the
    tool has turned on by ``alpha = c F T`` per tick, and only its component
    along the current azimuthal direction changes the cone angle.  Over the
    application tick (exact rotation) the per-tick gain is multiplied by

    .. math::

        \kappa(A) = \frac{\sin((A + 1)\alpha) - \sin(A\alpha)}{\alpha}
                  = \cos\big((A + \tfrac12)\alpha\big)
                    \frac{\sin(\alpha/2)}{\alpha/2}

    (derived in :func:`symbolic.derive.rotating_frame`), with the fixture's
    age ``A = d + L N + i`` for the command formed at tick ``i`` of a frame
    and the human's ``A = d``.  These are the factors :func:`plant_arrays`
    puts on ``a`` (``kappa_m[i]``, inside the ``N``-tick lifting) and ``h``.

    Parameters
    ----------
    task, user, c, c_tau, k_d, force, servo_period, servo_delay,
    sensor_period, sensor_latency, human_gain, human_delay, error_scale
        As for :func:`plant_arrays` (arrays broadcast); only ``c``,
        ``force`` and the timing enter.

    Returns
    -------
    kappa_m : ndarray, shape (..., N)
        Fixture factor of the command formed at tick ``i`` of a frame.
    kappa_h : ndarray, shape (...)
        Human factor (1 for the perfect user, who has no such term).

    Examples
    --------
    >>> km, kh = rotation_factors("rcm", "human", c=5.0, c_tau=0.3, k_d=0.08,
    ...                           force=2.0, servo_period=1/300,
    ...                           servo_delay=10/300, human_gain=0.2,
    ...                           human_delay=0.15)
    >>> print(np.round(km, 6), round(float(kh), 6))
    [0.939329] 0.939329
    """
    task = _as_task(task)
    p, shape, st, T, _ = _validate(
        task, user, c, c_tau, k_d, force, human_gain, error_scale,
        servo_period, servo_delay, sensor_period, sensor_latency, human_delay)
    km, kh = _rotation(task, user, p, shape, st, T)
    km = np.ones(shape + (st.sensor_ticks,)) if km is None else np.array(km)
    kh = np.ones(shape) if kh is None else np.array(kh)
    return km, kh
