r"""Linearised fixture plants: vectorised matrices and python-control systems.

The matrices are assembled in numpy from the coefficients of the sympy
linearisation (:func:`symbolic.derive.linearise`, lambdified with
``cse=True``; kept on disk by :mod:`symbolic.cache`), with the
shift-register structure of
:func:`symbolic.derive.tick_model` (tested equal to it for small delays).

The canonical model (see :mod:`symbolic.timing` for the state layout)
---------------------------------------------------------------------
Per servo tick ``k`` (period ``T``), with ``x`` the fixture's error input
(measured units), held over a sensor frame of ``N`` ticks:

.. math::

    v[k] = \kappa_m(i)\, \beta_m x - \kappa_h \beta_h K_h e[k - d_h],
    \qquad e[k+1] = e[k] + T v[k - d],

at tick ``i`` of the frame, where ``beta_m = -a/s``,
``a = c (1 - c_tau) F s k_d / (1 - k_d)`` (the fixture loop gain, 1/s) and
``beta_h K_h = h = c c_tau K_h`` (the human loop gain, 1/s) come out of the
derivation.  The held measured error is ``e_m = s e[(j - L) N]`` during
frame ``j``.  ``kappa_m(i) = kappa(d + L N + i)`` and ``kappa_h = kappa(d)``
are the factors of the cone's rotating error frame
(:func:`rotation_factors`, derived in
:func:`symbolic.derive.rotating_frame`: the correction commanded from a
sample acts when the tool has turned on about the cone axis); both are 1
for the straight path.  With ``N > 1`` the model is lifted to the frame
rate: over a frame the ticks ``z -> M z + kappa_m(i) b x`` give
``z -> M^N z + (sum_{i<N} kappa_m(i) M^(N-1-i) b) x`` (for the path, with
all factors 1, computed as the ``N``-th power of the augmented matrix
``[[M, b], [0, 1]]``; for the cone by Horner's rule over the ticks).  The
closed loop stays affine and of rank one in ``g = k_d / (1 - k_d)``: the
factors depend on ``c, F, T`` and the timing only.

Inputs, outputs and signs
-------------------------
``kind="loop"`` (:func:`fixture_loop`)
    Input: the fixture's error input ``x`` (error units).  Output:
    ``-e_m``.  Its transfer function ``L(z)`` has positive DC sign (an
    integrator ``T a / (z - 1)`` at low frequency for the perfect user);
    the human loop stays closed inside it.
``kind="closed"`` (:func:`closed_loop`)
    Input: a reference offset ``r`` (error units): the fixture sees
    ``x = e_m - r``, i.e. ``-r`` is an additive signal at its error input.
    Output: the measured error ``e_m``.  With this sign
    ``closed_loop == control.feedback(fixture_loop, 1)`` in poles *and*
    transfer function: the same ``A`` and ``D = 0``, with ``B`` and ``C``
    both negated (feedback's output is ``-e_m``, its input ``r``); its DC
    gain is ``a / (a + h)`` (1 for the perfect user).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from models._checks import check_range, check_time

from .timing import structure_of

__all__ = [
    "PlantArrays",
    "plant_arrays",
    "closed_loop",
    "fixture_loop",
    "loop_gains",
    "rotation_factors",
    "characteristic_coefficients",
    "structure_of",
    "ENTRY_MAX",
]

#: Largest magnitude of an entry of the assembled matrices: the square root
#: of the float range (1.8e308).  Eigenvalue, SVD and norm computations
#: square the entries (LAPACK's scaling does not rescue an infinite one), so
#: a loop whose per-tick gains lift past it cannot be analysed in floating
#: point.  On the path with the camera's 10 ticks per frame the lifted
#: matrix holds the 10th power of the per-tick gain: the bound refuses, e.g.,
#: ``arm_stiffness`` above about 1e20 N/m (10 orders above a human arm's
#: 0.1-1 kN/m) and ``force`` above about 1e19 N.
ENTRY_MAX = 1e150

_TASKS = ("rcm", "path")
_USERS = ("perfect", "human")
_KINDS = ("closed", "loop")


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


# --------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------
def _as_task(task):
    """``"rcm"``/``"path"`` as they are, else the :class:`models.fixtures.Fixture`
    that ``task`` is or names (:func:`models.fixtures.registry.as_task`)."""
    if isinstance(task, str) and task in _TASKS:
        return task
    from models.fixtures.registry import as_task

    return as_task(task)


def _family(task):
    """The paper task whose units ``task`` takes (``"rcm"`` rotation,
    ``"path"`` translation)."""
    if isinstance(task, str):
        return task
    from models.fixtures.registry import unit_family

    return unit_family(task)


def _label(task):
    return task if isinstance(task, str) else f"fixture {task.name}"


def _derivation(task, user):
    """The numeric derivation of ``task``: the paper's two from
    :func:`symbolic.cache.numeric_derivation`, a fixture's from the generic
    derivation (:func:`symbolic.fixture_plants.fixture_derivation`)."""
    if isinstance(task, str):
        from .cache import numeric_derivation

        return numeric_derivation(task, user)
    from .fixture_plants import fixture_derivation

    return fixture_derivation(task, user)


def _moving_frame(task, user):
    """True when the loop carries the per-tick factors of a moving error
    frame: the cone (``rotating_frame``), or a fixture whose reference moves
    (a circle: turn ``c F T / R`` a tick)."""
    task = _as_task(task)
    if isinstance(task, str):
        from .derive import rotating_frame

        return bool(rotating_frame(task, user).rotates)
    der = _derivation(task, user)
    return der.rotation is not None or der.rotation_h is not None


def _check_task_user(task, user):
    if not isinstance(task, str):
        from models.fixtures import Fixture

        if not isinstance(task, Fixture):
            raise ValueError(f"task={task!r} is not one of {_TASKS} or a fixture")
    elif task not in _TASKS:
        raise ValueError(f"task={task!r} is not one of {_TASKS}")
    if user not in _USERS:
        raise ValueError(f"user={user!r} is not one of {_USERS}")


def _check_param(value, name, lo, hi, *, lo_open, hi_open, unit=""):
    """Validate a scalar or array parameter against ``lo``/``hi``."""
    return check_range(value, name, lo, hi, lo_open=lo_open, hi_open=hi_open,
                       unit=unit)


def _arm_terms(task, user, arm_mass, arm_damping, arm_stiffness, lever_arm,
               servo_period):
    """Validated arm impedance as the coefficients ``(c0, c1, c2)`` of
    ``f_a = -(c0 e[k] + c1 e[k-1] + c2 e[k-2])``, or None when it is off.

    ``f_a = -r^2 (M e'' + B e' + K e)`` with the backward differences of the
    simulator (``models.simulate``): ``c0 = r^2 (M/T^2 + B/T + K)``, ``c1 =
    -r^2 (2 M/T^2 + B/T)``, ``c2 = r^2 M/T^2``; ``r`` the lever arm on the
    cone (m), 1 on the path.
    """
    _check_task_user(task, user)
    T = check_time(servo_period, "servo_period", positive=True)
    vals = {}
    for name, v, unit in (("arm_mass", arm_mass, "kg"),
                          ("arm_damping", arm_damping, "N s/m"),
                          ("arm_stiffness", arm_stiffness, "N/m"),
                          ("lever_arm", lever_arm, "m")):
        a = _check_param(v, name, 0.0, None, lo_open=(name == "lever_arm"),
                         hi_open=True, unit=unit)
        if a.ndim:
            raise ValueError(f"{name} must be a scalar (got shape {a.shape})")
        vals[name] = float(a)
    M, B, K = vals["arm_mass"], vals["arm_damping"], vals["arm_stiffness"]
    if not (M or B or K):
        return None
    if user != "human":
        raise ValueError(
            f"arm_mass={M:g}, arm_damping={B:g}, arm_stiffness={K:g} are not "
            f"allowed with user={user!r} (allowed: 0; the arm is the operator's, "
            f"use user='human')")
    r2 = vals["lever_arm"] ** 2 if _family(task) == "rcm" else 1.0
    return (r2 * (M / T**2 + B / T + K), -r2 * (2.0 * M / T**2 + B / T),
            r2 * M / T**2)


def _validate(task, user, c, c_tau, k_d, force, human_gain, error_scale,
              servo_period, servo_delay, sensor_period, sensor_latency,
              human_delay, arm=False):
    _check_task_user(task, user)
    fam = _family(task)
    unit_c = "m/(N s)" if fam == "path" else "rad/(N m s)"
    p = dict(
        c=_check_param(c, "c", 0.0, None, lo_open=True, hi_open=True,
                       unit=unit_c),
        c_tau=_check_param(c_tau, "c_tau", 0.0, 1.0, lo_open=False,
                           hi_open=False),
        k_d=_check_param(k_d, "k_d", 0.0, 1.0, lo_open=False, hi_open=True),
        force=_check_param(force, "force", 0.0, None, lo_open=True,
                           hi_open=True,
                           unit="N" if fam == "path" else "N m"),
        human_gain=_check_param(human_gain, "human_gain", 0.0, None,
                                lo_open=False, hi_open=True,
                                unit="N/m" if fam == "path" else "N m/rad"),
        error_scale=_check_param(error_scale, "error_scale", 0.0, None,
                                 lo_open=True, hi_open=True,
                                 unit="per m" if fam == "path" else "per rad"),
    )
    try:
        shape = np.broadcast_shapes(*(v.shape for v in p.values()))
    except ValueError as exc:
        shapes = ", ".join(f"{k} {v.shape}" for k, v in p.items())
        raise ValueError(f"parameter arrays do not broadcast: {shapes}") from exc
    st = structure_of(servo_period=servo_period, servo_delay=servo_delay,
                      sensor_period=sensor_period,
                      sensor_latency=sensor_latency, human_delay=human_delay,
                      arm=arm)
    if user == "perfect":
        if np.any(p["human_gain"] != 0):
            raise ValueError(
                f"human_gain={float(np.max(p['human_gain'])):g} is not allowed "
                f"with user='perfect' (allowed: 0; the perfect user has no "
                f"corrective force, use user='human')"
            )
        if st.human_delay_ticks != 0:
            raise ValueError(
                f"human_delay={float(human_delay):g} s is not allowed with "
                f"user='perfect' (allowed: 0; use user='human')"
            )
    T = float(servo_period)
    dt = T if st.sensor_ticks == 1 else float(sensor_period)
    return p, shape, st, T, dt


def _rotation(task, user, p, shape, st, T):
    """Per-tick rotation factors from the lambdified derivation.

    Returns ``(km, kh)``: ``km`` of shape ``shape + (N,)``, the factor of
    the fixture's command formed at tick ``i`` of a frame (age
    ``d + L N + i``), and ``kh`` of shape ``shape``, the human's (age
    ``d``); ``(None, None)`` when the factors are identically 1 (path).
    """
    der = _derivation(task, user)
    fn = der.rotation
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    args = [p[k][..., None] for k in ("c", "c_tau", "k_d", "force",
                                      "error_scale", "human_gain")]
    age = d + L * N + np.arange(N)
    if not isinstance(task, str):  # a fixture: its own factor for each term
        fh = der.rotation_h
        if fn is None and fh is None:
            return None, None
        km = np.ones(shape + (N,)) if fn is None else np.broadcast_to(
            np.asarray(fn(*args, T, age), dtype=float), shape + (N,))
        if user != "human":
            return km, None
        kh = np.ones(shape) if fh is None else np.broadcast_to(np.asarray(
            fh(*(a[..., 0] for a in args), T, float(d)), dtype=float), shape)
        return km, kh
    if fn is None:
        return None, None
    km = np.broadcast_to(np.asarray(fn(*args, T, age), dtype=float),
                         shape + (N,))
    if user != "human":
        return km, None
    kh = np.broadcast_to(np.asarray(fn(*args, T, np.array([d])),
                                    dtype=float)[..., 0], shape)
    return km, kh


def _coefficients(task, user, p, shape):
    """Broadcast ``(beta_e, beta_m, beta_h)`` from the lambdified derivation."""
    fn = _derivation(task, user).coefficients
    out = fn(p["c"], p["c_tau"], p["k_d"], p["force"], p["error_scale"],
             p["human_gain"])
    return [np.broadcast_to(np.asarray(b, dtype=float), shape) for b in out]


# --------------------------------------------------------------------------
# assembly
# --------------------------------------------------------------------------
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
    m = st.error_line
    if m:
        M[..., d + 1, 0] = 1.0
        for i in range(2, m + 1):
            M[..., d + i, d + i - 1] = 1.0
    return M, b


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
    N, nt, n = st.sensor_ticks, st.n_tick, st.n_states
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
    A = np.zeros(shape + (n, n))
    A[..., :nt, :nt] = Phi
    for ell in range(1, st.frame_line + 1):
        A[..., nt + ell - 1, 0 if ell == 1 else nt + ell - 2] = 1.0
    Bx = np.zeros(shape + (n,))
    Bx[..., :nt] = Gam
    Cy = np.zeros(shape + (n,))
    Cy[..., st.sensor_index] = s
    if kind == "loop":
        B, C = Bx, -Cy
    else:
        A = A + Bx[..., :, None] * Cy[..., None, :]
        B, C = -Bx, Cy
    return A, B[..., :, None], C[..., None, :], np.zeros(shape + (1, 1))


def _largest(arrays):
    """Largest magnitude in the arrays (inf if any entry is not finite)."""
    big = 0.0
    for a in arrays:
        if a.size:
            hi, lo = float(np.max(a)), float(np.min(a))
            if not (np.isfinite(hi) and np.isfinite(lo)):
                return math.inf
            big = max(big, hi, -lo)
    return big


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
    names = st.state_names()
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

        \kappa(A) = rac{\sin((A + 1)lpha) - \sin(Alpha)}{lpha}
                  = \cosig((A + 	frac12)lphaig)
                    rac{\sin(lpha/2)}{lpha/2}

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


# --------------------------------------------------------------------------
# python-control systems
# --------------------------------------------------------------------------
def _statespace(pa, task, user):
    import control

    if pa.shape != ():
        raise ValueError(
            f"closed_loop/fixture_loop need scalar c, c_tau, k_d, force, "
            f"human_gain and error_scale (got arrays of broadcast shape "
            f"{pa.shape}); use plant_arrays for arrays")
    inp, out = ("r", "e_m") if pa.kind == "closed" else ("x", "-e_m")
    task = _as_task(task)
    label = task if isinstance(task, str) else f"fixture_{task.name}"
    name = f"{label}_{user}_{pa.kind}"
    return control.ss(pa.A, pa.B, pa.C, pa.D, pa.dt, inputs=[inp],
                      outputs=[out], states=list(pa.state_names), name=name)


def closed_loop(task, user, *, c, c_tau, k_d, force, servo_period,
                servo_delay=0.0, sensor_period=None, sensor_latency=0.0,
                human_gain=0.0, human_delay=0.0, error_scale=1.0,
                arm_mass=0.0, arm_damping=0.0, arm_stiffness=0.0,
                lever_arm=0.1, force_filter_hz=None, virtual_mass=0.0,
                velocity_bandwidth_hz=None):
    """Linearised closed loop of the fixture as a python-control system.

    Input ``r`` (error units): a reference offset, the fixture's error input
    being ``e_m - r``.  Output: the measured error ``e_m`` (error units).
    Discrete time with ``dt = servo_period``, or ``dt = sensor_period``
    (lifted) when the sensor frame is ``N > 1`` ticks.  Same ``A`` and
    transfer function as ``control.feedback(fixture_loop(...), 1)`` (whose
    ``B`` and ``C`` are both negated: its output is ``-e_m``).

    Parameters
    ----------
    task, user, c, c_tau, k_d, force, servo_period, servo_delay,
    sensor_period, sensor_latency, human_gain, human_delay, error_scale,
    arm_mass, arm_damping, arm_stiffness, lever_arm, force_filter_hz,
    virtual_mass, velocity_bandwidth_hz
        As for :func:`plant_arrays`, scalars only.

    Returns
    -------
    control.StateSpace

    Raises
    ------
    ValueError, TypeError
        As for :func:`plant_arrays`; ValueError for array parameters.

    Examples
    --------
    >>> sys = closed_loop("path", "perfect", c=0.004, c_tau=0.3, k_d=0.5,
    ...                   force=2.0, servo_period=1/300,
    ...                   error_scale=22360.68)
    >>> round(float(abs(sys.poles()[0])), 6)
    0.582601
    """
    pa = plant_arrays(task, user, kind="closed", c=c, c_tau=c_tau, k_d=k_d,
                      force=force, servo_period=servo_period,
                      servo_delay=servo_delay, sensor_period=sensor_period,
                      sensor_latency=sensor_latency, human_gain=human_gain,
                      human_delay=human_delay, error_scale=error_scale,
                      arm_mass=arm_mass, arm_damping=arm_damping,
                      arm_stiffness=arm_stiffness, lever_arm=lever_arm,
                      force_filter_hz=force_filter_hz,
                      virtual_mass=virtual_mass,
                      velocity_bandwidth_hz=velocity_bandwidth_hz)
    return _statespace(pa, task, user)


def fixture_loop(task, user, *, c, c_tau, k_d, force, servo_period,
                 servo_delay=0.0, sensor_period=None, sensor_latency=0.0,
                 human_gain=0.0, human_delay=0.0, error_scale=1.0,
                 arm_mass=0.0, arm_damping=0.0, arm_stiffness=0.0,
                 lever_arm=0.1, force_filter_hz=None, virtual_mass=0.0,
                 velocity_bandwidth_hz=None):
    """Fixture loop broken at the fixture's error input, ``L(z)``.

    Input ``x``: the fixture's error input (error units).  Output:
    ``-e_m``, so that ``L(1) > 0`` (an integrator for the perfect user) and
    ``control.feedback(fixture_loop(...), 1)`` is :func:`closed_loop`.  The
    human loop stays closed inside ``L``.  For margins: ``L`` is ``a``
    times a plant, so a gain margin ``g`` is a factor ``g`` on ``a``.

    Parameters
    ----------
    task, user, c, c_tau, k_d, force, servo_period, servo_delay,
    sensor_period, sensor_latency, human_gain, human_delay, error_scale,
    arm_mass, arm_damping, arm_stiffness, lever_arm, force_filter_hz,
    virtual_mass, velocity_bandwidth_hz
        As for :func:`plant_arrays`, scalars only.

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import numpy as np
    >>> L = fixture_loop("rcm", "perfect", c=5.0, c_tau=0.0, k_d=0.5,
    ...                  force=0.2, servo_period=1/300)
    >>> print(np.round(L.A, 6), np.round(L.B, 6), L.C)
    [[1.]] [[-0.003333]] [[-1.]]
    """
    pa = plant_arrays(task, user, kind="loop", c=c, c_tau=c_tau, k_d=k_d,
                      force=force, servo_period=servo_period,
                      servo_delay=servo_delay, sensor_period=sensor_period,
                      sensor_latency=sensor_latency, human_gain=human_gain,
                      human_delay=human_delay, error_scale=error_scale,
                      arm_mass=arm_mass, arm_damping=arm_damping,
                      arm_stiffness=arm_stiffness, lever_arm=lever_arm,
                      force_filter_hz=force_filter_hz,
                      virtual_mass=virtual_mass,
                      velocity_bandwidth_hz=velocity_bandwidth_hz)
    return _statespace(pa, task, user)


# --------------------------------------------------------------------------
# characteristic polynomial
# --------------------------------------------------------------------------
def _poly_from_roots(roots):
    """Monic coefficients (highest first) from stacked roots (..., n)."""
    n = roots.shape[-1]
    coef = np.zeros(roots.shape[:-1] + (n + 1,), dtype=complex)
    coef[..., 0] = 1.0
    for i in range(n):
        coef[..., 1:i + 2] = (coef[..., 1:i + 2]
                              - roots[..., i, None] * coef[..., :i + 1])
    return coef.real


def _poly_by_interpolation(A):
    """Coefficients of det(z I - A) from its values at n + 1 roots of unity.

    ``p(w_k) = det(w_k I - A)`` (batched LU) at ``w_k = exp(2 pi i k/(n+1))``
    and an inverse DFT; exact in exact arithmetic and independent of the
    eigenvalue solver.  Loops over the ``n + 1`` nodes, not over points.
    """
    n = A.shape[-1]
    K = n + 1
    w = np.exp(2j * np.pi * np.arange(K) / K)
    eye = np.eye(n)
    vals = np.empty(A.shape[:-2] + (K,), dtype=complex)
    for k in range(K):
        vals[..., k] = np.linalg.det(w[k] * eye - A)
    c = np.fft.fft(vals, axis=-1).real / K  # ascending powers
    c = c[..., ::-1].copy()
    c[..., 0] = 1.0  # monic (exact)
    return c


# --------------------------------------------------------------------------
# the lifted human loop (N > 1): closed form of the frame-rate polynomial
# --------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _merged_tables(chi_exps, N, nt, r, unit_kappa):
    """:func:`_lifted_tables` with the terms that evaluate to the same
    monomial merged (exact integer sums): the constant terms ``w^nt`` and
    ``-w^(nt-1)`` of ``chi`` folded into the weight, and, when every
    ``kappa_m(i) = 1`` (the path), the tick ``i`` too.  Returns ``(p0, q)``
    lists of ``(z_exponent, n_var, i, int)`` (``n_var`` the powers of the
    varying terms, ``i`` None when merged), zero weights dropped.
    """
    p0, q = _lifted_tables(chi_exps, N, nt, r)

    def merge(rows, drop_i):
        acc = {}
        for zexp, n, i, v in rows:
            key = (zexp, n[2:], None if drop_i else i)
            acc[key] = acc.get(key, 0) + (-v if n[1] % 2 else v)
        return tuple((z, nv, i, v) for (z, nv, i), v in sorted(
            acc.items(), key=lambda kv: (kv[0][0], kv[0][1], -1 if kv[0][2] is None
                                         else kv[0][2])) if v)

    return merge(p0, True), merge(q, unit_kappa)


@functools.lru_cache(maxsize=64)
def _lifted_tables(chi_exps, N, nt, r):
    r"""Integer tables of the lifted polynomial (see :func:`_lifted_coefficients`).

    ``chi_exps`` the exponents ``e_t`` of the formal terms ``gamma_t w^{e_t}``
    of the tick-rate polynomial ``chi``; ``E(w) = prod_{k=1}^{N-1} chi(omega^k
    w) = sum_n C_n gamma^n w^{e(n)}`` over multi-indices ``n`` (``sum n_t =
    N - 1``), ``omega = exp(2 pi i / N)``, by dynamic programming over ``k``.
    Every ``C_n`` is a rational integer (``E`` is invariant under the Galois
    automorphisms ``omega -> omega^g``, which permute the factors), so the
    floating-point sums are rounded to integers and checked.

    Returns ``(p0, q)``: lists of ``(z_exponent, n, i, int)``, ``i`` the tick
    of the frame (``None`` for ``p0``), with the sign ``(-1)^{(N-1) nt}``
    included.
    """
    T = len(chi_exps)
    w = np.exp(2j * np.pi * np.arange(N) / N)
    states = {(0,) * T: 1.0 + 0j}
    for k in range(1, N):
        new = {}
        for n, C in states.items():
            for t, e in enumerate(chi_exps):
                m = n[:t] + (n[t] + 1,) + n[t + 1:]
                new[m] = new.get(m, 0j) + C * w[(k * e) % N]
        states = new
    sign = -1 if ((N - 1) * nt) % 2 else 1

    def integer(C):
        v = round(C.real)
        if abs(C - v) > 1e-6 * max(1.0, abs(C)):  # pragma: no cover (a bug)
            raise AssertionError(f"lifted table entry {C} is not an integer")
        return int(v)

    E = {n: integer(C) for n, C in states.items()}
    E = {n: v for n, v in E.items() if v}
    expo = {n: sum(c * e for c, e in zip(n, chi_exps)) for n in E}
    p0 = {}
    for n, v in E.items():
        for t, e in enumerate(chi_exps):
            m = n[:t] + (n[t] + 1,) + n[t + 1:]
            p0[m] = p0.get(m, 0) + v
    p0_rows = []
    for n, v in p0.items():
        e = sum(c * x for c, x in zip(n, chi_exps))
        if v == 0:
            continue
        if e % N:  # pragma: no cover (a bug: p0 is a polynomial in w^N)
            raise AssertionError("lifted p0 has a term off the lattice w^N")
        p0_rows.append((e // N, n, None, sign * v))
    q_rows = []
    for n, v in E.items():
        for i in range(N):  # K(w) = sum_i kappa_i w^(N-1-i)
            e = r + 1 + (N - 1 - i) + expo[n]
            if e % N == 0:
                q_rows.append((e // N - 1, n, i, sign * v))
    return tuple(p0_rows), tuple(q_rows)


def _lifted_coefficients(st, Ta, Th, km, arm_T, shape, narrow=False):
    r"""Characteristic coefficients of the lifted (``N > 1``) human loop.

    The tick-rate loop without the fixture, ``x[k+1] = M x[k] + b u[k]``, has
    ``chi(w) = det(w I - M) = w^{d+m}(w - 1) + T h kappa_h w^{m-d_h}
    (+ T beta_h kappa_h (c_0 w^m + c_1 w^{m-1} + c_2 w^{m-2})`` with the arm),
    and the fixture's input reaches the held sample ``e[k - l]`` through
    ``c^T (w I - M)^{-1} b = -T a w^{m-l} / chi(w)`` (``l = L N`` when the
    sample is read from the error line, else 0 and a frame register of ``L``
    states follows).  Lifting to the frame (``z = w^N``, ``A = M^N + G c^T``,
    ``G = sum_i kappa_m(i) M^{N-1-i} b``), with ``s_k = omega^k w``:

    .. math::

        \det(zI - M^N) = p_0(z) = (-1)^{(N-1) n_t} \prod_{k=0}^{N-1} \chi(s_k),

        c^T (zI - M^N)^{-1} G = \frac{1}{N z} \sum_k s_k\,
            \frac{-T a\, s_k^{m-l}}{\chi(s_k)} K(s_k),
        \qquad K(w) = \sum_i \kappa_m(i)\, w^{N-1-i}

    (from ``(zI - M^N)^{-1} = (N z)^{-1} sum_k s_k (s_k I - M)^{-1}`` and
    ``c^T (sI - M)^{-1} M^j b = s^j c^T (sI - M)^{-1} b`` minus a polynomial
    of degree ``< j`` that the sum over ``k`` removes), so by the matrix
    determinant lemma

    .. math::

        P(z) = z^{L'} p_0(z) + T a\, Q(z), \qquad
        Q(z) = (-1)^{(N-1) n_t} \sum_{N | e} F_e\, z^{e/N - 1},
        \quad F(w) = w^{m-l+1} K(w) \prod_{k=1}^{N-1} \chi(s_k)

    (``L'`` the frame register).  The products are expanded over formal
    monomials with exact integer weights (:func:`_lifted_tables`), so every
    coefficient is a short sum of products of the parameters: no
    cancellation of large terms, exact zeros where the structure has them.
    Tested against ``det(zI - A)`` of :func:`plant_arrays`.

    Returns ``(coef, relerr)``: coefficients (``shape + (n + 1,)``, highest
    power first) and a bound on the relative rounding error of each (the
    sum of the terms' magnitudes times ``(terms + N + 6) eps``, over the
    coefficient; 0 where the coefficient is 0).  With ``narrow``: only the
    columns that have a term, ``((cols, values, n + 1), relerr)`` with
    ``values`` and ``relerr`` of shape ``shape + (cols.size,)`` (every other
    coefficient is an exact 0; the values are the dense result's, bitwise).
    """
    N, L = st.sensor_ticks, st.latency_frames
    dh, m, nt, n = st.human_delay_ticks, st.error_line, st.n_tick, st.n_states
    fl = st.frame_line
    ell = L * N if st.merged else 0
    # formal terms of chi: w^nt, -w^(nt-1), Th w^(m-dh), arm terms
    exps = [nt, nt - 1, m - dh]
    gam = [1.0, -1.0, Th]
    if arm_T is not None:
        for j, g in enumerate(arm_T):
            exps.append(m - j)
            gam.append(g)
    unit = bool(np.all(np.asarray(km) == 1.0))
    p0_rows, q_rows = _merged_tables(tuple(exps), N, nt, m - ell, unit)
    # p0 and Q depend on the human (and arm) terms only: evaluated at their
    # own broadcast shape, then P = z^L' p0 + T a Q over the full shape
    gam = [_compact(np.asarray(g, dtype=float)) for g in gam]
    km = _compact(np.asarray(km, dtype=float))
    sub = np.broadcast_shapes(*(g.shape for g in gam[2:]), km.shape[:-1])
    gam = [np.broadcast_to(g, sub) for g in gam]
    pw = {}

    def power(t, k):
        if (t, k) not in pw:
            pw[t, k] = np.ones(sub) if k == 0 else power(t, k - 1) * gam[t]
        return pw[t, k]

    def mono(nv):  # powers of the varying terms (t >= 2)
        out = np.ones(sub)
        for t, k in enumerate(nv, start=2):
            if k:
                out = out * power(t, k)
        return out

    p0 = np.zeros(sub + (n + 1,))
    p0mag = np.zeros(sub + (n + 1,))
    Q = np.zeros(sub + (n + 1,))
    Qmag = np.zeros(sub + (n + 1,))
    count = np.zeros(n + 1, dtype=np.int64)
    for zexp, nn, _, v in p0_rows:
        term = v * mono(nn)
        col = n - (zexp + fl)
        p0[..., col] += term
        p0mag[..., col] += np.abs(term)
        count[col] += 1
    kmb = np.broadcast_to(km, sub + km.shape[-1:])
    for zexp, nn, i, v in q_rows:
        term = v * mono(nn) if i is None else v * (mono(nn) * kmb[..., i])
        col = n - zexp
        Q[..., col] += term
        Qmag[..., col] += np.abs(term)
        count[col] += 1
    Ta = np.asarray(Ta, dtype=float)
    # only the columns with a term (the rest are exact zeros): p0 + Ta Q
    # there, in one (columns, cells) block, scattered into the dense result
    nzc = np.flatnonzero(count)
    p0c = np.moveaxis(p0[..., nzc], -1, 0)
    Qc = np.moveaxis(Q[..., nzc], -1, 0)
    cnz = p0c + Ta[None] * Qc  # (columns,) + shape
    mnz = np.moveaxis(p0mag[..., nzc], -1, 0) + np.abs(Ta)[None] * np.moveaxis(
        Qmag[..., nzc], -1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rnz = ((count[nzc] + N + 6) * np.finfo(float).eps).reshape(
            (-1,) + (1,) * (cnz.ndim - 1)) * mnz / np.abs(cnz)
    rnz[(cnz == 0) & (mnz == 0)] = 0.0  # exact zeros; a cancelled sum stays inf
    full = np.broadcast_shapes(shape, cnz.shape[1:])
    if narrow:
        if nzc[0] != 0:  # pragma: no cover (the monic term always has a term)
            raise AssertionError("lifted polynomial without its leading term")
        # (columns,) + shape blocks seen as shape + (columns,): each column
        # contiguous (the routes read the coefficients column by column)
        vals = np.array(np.broadcast_to(cnz, (nzc.size,) + full))
        vals[0] = 1.0
        relv = np.broadcast_to(rnz, (nzc.size,) + full)
        return (nzc, np.moveaxis(vals, 0, -1), n + 1), np.moveaxis(relv, 0, -1)
    coef = np.zeros(full + (n + 1,))
    rel = np.zeros(full + (n + 1,))
    coef[..., nzc] = np.moveaxis(np.broadcast_to(cnz, (nzc.size,) + full), 0, -1)
    rel[..., nzc] = np.moveaxis(np.broadcast_to(rnz, (nzc.size,) + full), 0, -1)
    coef[..., 0] = 1.0  # monic (exact: the single term w^(N nt))
    return coef, rel


def _compact(a):
    """``a`` without its broadcast (zero-stride) extent: size 1 on those axes,
    so that products stay small and broadcast later."""
    a = np.asarray(a)
    return a[tuple(slice(0, 1) if (st == 0 and n > 1) else slice(None)
                   for st, n in zip(a.strides, a.shape))]


def _structure_from(task, user, p, shape, st, T, arm, bound=False, narrow=False):
    """The ``method="structure"`` closed forms of :func:`characteristic_coefficients`.

    Returns ``(coef, relerr)``: ``relerr`` the per-coefficient bound on the
    relative rounding error of the lifted human loop
    (:func:`_lifted_coefficients`), None for the other closed forms (at most
    two terms per coefficient) unless ``bound``: then their bound too,
    ``(terms + 4) eps`` times the sum of the terms' magnitudes over the
    coefficient (the products ``T a kappa``, ``T h kappa`` as computed).
    With ``narrow``: ``((cols, values, n + 1), relerr)``, only the columns
    that have a term (ascending; every other coefficient is an exact 0),
    ``values`` and ``relerr`` of shape ``shape + (cols.size,)``, the dense
    result's values bitwise.
    """
    _, bm, bh = _coefficients(task, user, p, shape)
    Ta = -T * p["error_scale"] * bm
    Th = T * _compact(np.broadcast_to(p["human_gain"], shape)) * _compact(bh)
    d, N, L, dh = (st.servo_delay_ticks, st.sensor_ticks,
                   st.latency_frames, st.human_delay_ticks)
    km, kh = _rotation(task, user, p, shape, st, T)
    if km is None:  # the path: all factors 1 (broadcast, not per cell)
        km = np.ones(N)
    if kh is None:
        kh = np.ones(())
    n = st.n_states
    extra = [0]  # terms every coefficient's bound counts besides its own
    if narrow:  # the columns with a term, as the dense code adds them
        terms = {0: [np.ones(shape)]}

        def add(col, term):
            terms.setdefault(col, []).append(term)

        def result():
            cols = np.array(sorted(terms), dtype=np.int64)
            # (columns,) + shape, seen as shape + (columns,): columns contiguous
            vals = np.zeros((cols.size,) + shape)
            mag = np.zeros((cols.size,) + shape) if bound else None
            cnt = np.zeros(cols.size)
            for i, col in enumerate(cols):
                for k, term in enumerate(terms[col]):
                    vals[i] += term
                    if bound and not (col == 0 and k == 0):
                        mag[i] += np.abs(term)
                        cnt[i] += 1
            if not bound:
                return (cols, np.moveaxis(vals, 0, -1), n + 1), None
            mag[0] = 1.0
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = ((cnt + extra[0] + 4) * np.finfo(float).eps).reshape(
                    (-1,) + (1,) * len(shape)) * mag / np.abs(vals)
            rel[(vals == 0) & (mag == 0)] = 0.0
            return (cols, np.moveaxis(vals, 0, -1), n + 1), np.moveaxis(rel, 0, -1)
    else:
        coef = np.zeros(shape + (n + 1,))
        coef[..., 0] = 1.0
        mag = np.zeros(shape + (n + 1,)) if bound else None
        count = np.zeros(n + 1)

        def add(col, term):  # coef[..., col] += term (and its magnitude)
            coef[..., col] += term
            if bound:
                mag[..., col] += np.abs(term)
                count[col] += 1

    def dense_result():
        if not bound:
            return coef, None
        mag[..., 0] = 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = (count + 4) * np.finfo(float).eps * mag / np.abs(coef)
        rel[(coef == 0) & (mag == 0)] = 0.0  # exact zeros; a cancelled sum stays inf
        return coef, rel

    if not narrow:
        result = dense_result
    if N == 1:
        m = st.error_line  # max(L, d_h)
        add(1, -1.0)
        add(n - (m - L), Ta * km[..., 0])
        if user == "human":
            add(n - (m - dh), Th * kh)
        if arm is not None:
            Tb = T * bh * kh
            for j, ci in enumerate(arm):  # c_j z^(m-j)
                add(n - (m - j), Tb * ci)
        return result()
    if user == "human":
        arm_T = None if arm is None else tuple(T * bh * kh * ci for ci in arm)
        if narrow:
            return _lifted_coefficients(st, Ta, Th * kh, km, arm_T, shape, narrow=True)
        return _lifted_coefficients(st, Ta, Th * kh, km, arm_T, shape)
    q, rho = divmod(d, N)
    # core polynomial placed at the top; the rest are zero roots
    add(1, -1.0)
    K1 = km[..., :N - rho].sum(axis=-1)  # commands of frame j - q
    if rho:
        deg = q + L + 2
        add(deg - 1, Ta * K1)
        add(deg, Ta * km[..., N - rho:].sum(axis=-1))
    else:
        deg = q + L + 1
        add(deg, Ta * K1)
    if narrow:
        extra[0] = N  # the sums of N rotation factors
    else:
        count += N
    return result()


def _structure_coefficients(task, user, *, c, c_tau, k_d, force, servo_period,
                            servo_delay=0.0, sensor_period=None, sensor_latency=0.0,
                            human_gain=0.0, human_delay=0.0, error_scale=1.0,
                            arm_mass=0.0, arm_damping=0.0, arm_stiffness=0.0,
                            lever_arm=0.1, force_filter_hz=None,
                            virtual_mass=0.0, velocity_bandwidth_hz=None,
                            bound=False, narrow=False):
    """``characteristic_coefficients(..., method="structure")`` with the
    rounding bound: ``(coef, relerr)`` (see :func:`_structure_from`;
    ``bound=True``: a bound for every closed form; ``narrow=True``: only the
    columns that have a term)."""
    from .controller import controller_dynamics

    task = _as_task(task)
    if controller_dynamics(force_filter_hz, virtual_mass,
                           velocity_bandwidth_hz, task=_family(task)).active:
        raise ValueError(
            "method='structure' has no closed form with the controller "
            "elements (force_filter_hz, virtual_mass, velocity_bandwidth_hz)")

    arm = _arm_terms(task, user, arm_mass, arm_damping, arm_stiffness,
                     lever_arm, servo_period)
    p, shape, st, T, _ = _validate(
        task, user, c, c_tau, k_d, force, human_gain, error_scale,
        servo_period, servo_delay, sensor_period, sensor_latency, human_delay,
        arm=arm is not None)
    if not _derivation(task, user).beta_e_zero:
        raise ValueError(
            "method='structure' has no closed form when the fixture's "
            "velocity command depends on the true error (beta_e != 0)")
    return _structure_from(task, user, p, shape, st, T, arm, bound=bound, narrow=narrow)


def characteristic_coefficients(task, user, *, c, c_tau, k_d, force,
                                servo_period, servo_delay=0.0,
                                sensor_period=None, sensor_latency=0.0,
                                human_gain=0.0, human_delay=0.0,
                                error_scale=1.0, arm_mass=0.0,
                                arm_damping=0.0, arm_stiffness=0.0,
                                lever_arm=0.1, force_filter_hz=None,
                                virtual_mass=0.0, velocity_bandwidth_hz=None,
                                method="auto"):
    r"""Coefficients of ``det(z I - A)`` of the closed loop, vectorised.

    From the structure (exact closed forms, ``method="structure"``), with
    the rotation factors ``kappa`` of :func:`rotation_factors` (all 1 for
    the path):

    * ``N = 1``: with ``m = max(L, d_h)`` (``d_h = 0`` for the perfect user;
      at least 2 with the arm)

      .. math:: p(z) = z^{d+m}(z - 1) + T a \kappa(d+L)\, z^{m-L}
                + T h \kappa(d)\, z^{m-d_h}
                + T \beta_h \kappa(d) (c_0 z^m + c_1 z^{m-1} + c_2 z^{m-2}),

      the last term the arm's (``c_i`` of its backward differences, see
      :func:`plant_arrays`);

    * ``N > 1``, perfect user, ``d = qN + \rho`` (``0 <= \rho < N``): the
      frame-rate polynomial ``z^{q+L+1}(z-1) + T a(K_1 z + K_2)`` with
      ``K_1 = sum_{i < N-\rho} kappa(d+LN+i)`` and ``K_2`` the sum over
      the other ``\rho`` ticks (``N - \rho`` and ``\rho`` for the path),
      divided by ``z`` when ``\rho = 0``, times ``z`` to the remaining
      states (deadbeat servo-delay states).

    * ``N > 1``, human user: the lifted closed form of
      :func:`_lifted_coefficients` (products of the tick-rate polynomial at
      the ``N``-th roots of unity, expanded with exact integer weights).

    ``method="eig"`` forms the coefficients from the batched eigenvalues of
    the lifted ``A`` (their roots reproduce the poles); ``method="det"``
    interpolates ``det(w I - A)`` at the ``n + 1`` roots of unity (batched LU
    and an inverse DFT, independent of the eigenvalue solver); the two agree
    with the closed forms to about ``1e-14`` absolute.  Note
    that for the long human delay line (``n`` ~ 50) the small roots sit in
    coefficients of order ``1e-16``: use the eigenvalues (``closed_loop(...)
    .poles()``), not ``numpy.roots`` of these coefficients, for the poles.

    Parameters
    ----------
    task, user, c, c_tau, k_d, force, servo_period, servo_delay,
    sensor_period, sensor_latency, human_gain, human_delay, error_scale,
    arm_mass, arm_damping, arm_stiffness, lever_arm, force_filter_hz,
    virtual_mass, velocity_bandwidth_hz
        As for :func:`plant_arrays` (arrays broadcast).
    method : {"auto", "structure", "det", "eig"}
        ``"auto"`` uses the closed form where it exists (every model whose
        fixture command does not depend on the true error), else ``"eig"``.

    Returns
    -------
    coef : ndarray, shape (..., n + 1)
        Monic, highest power first (``numpy.roots`` order); ``n`` the number
        of states of :func:`plant_arrays`.

    Examples
    --------
    >>> import numpy as np
    >>> p = characteristic_coefficients("rcm", "perfect", c=5.0, c_tau=0.0,
    ...     k_d=0.5, force=0.2, servo_period=1/300, servo_delay=1/300)
    >>> np.round(p, 9)   # z^2 - z + T a kappa(1), kappa(1) = 1 - 1.3e-5
    array([ 1.        , -1.        ,  0.00333329])
    """
    if method not in ("auto", "structure", "det", "eig"):
        raise ValueError(f"method={method!r} is not one of ('auto', "
                         f"'structure', 'det', 'eig')")
    kw = dict(c=c, c_tau=c_tau, k_d=k_d, force=force,
              servo_period=servo_period, servo_delay=servo_delay,
              sensor_period=sensor_period, sensor_latency=sensor_latency,
              human_gain=human_gain, human_delay=human_delay,
              error_scale=error_scale, arm_mass=arm_mass,
              arm_damping=arm_damping, arm_stiffness=arm_stiffness,
              lever_arm=lever_arm, force_filter_hz=force_filter_hz,
              virtual_mass=virtual_mass,
              velocity_bandwidth_hz=velocity_bandwidth_hz)
    task = _as_task(task)
    arm = _arm_terms(task, user, arm_mass, arm_damping, arm_stiffness,
                     lever_arm, servo_period)
    p, shape, st, T, _ = _validate(
        task, user, c, c_tau, k_d, force, human_gain, error_scale,
        servo_period, servo_delay, sensor_period, sensor_latency, human_delay,
        arm=arm is not None)
    from .controller import controller_dynamics

    dynamic = controller_dynamics(force_filter_hz, virtual_mass,
                                  velocity_bandwidth_hz, task=_family(task)).active
    if dynamic and method == "structure":
        raise ValueError(
            "method='structure' has no closed form with the controller "
            "elements (force_filter_hz, virtual_mass, velocity_bandwidth_hz; "
            "allowed: method='det', 'eig' or 'auto')")
    closed_form = _derivation(task, user).beta_e_zero and not dynamic
    if method == "structure" and not closed_form:
        raise ValueError(
            "method='structure' has no closed form when the fixture's "
            "velocity command depends on the true error (beta_e != 0; "
            "allowed: method='det', 'eig' or 'auto')")
    if method == "eig" or (method == "auto" and not closed_form):
        A = plant_arrays(task, user, kind="closed", **kw).A
        return _poly_from_roots(np.linalg.eigvals(A))
    if method == "det":
        A = plant_arrays(task, user, kind="closed", **kw).A
        return _poly_by_interpolation(A)
    return _structure_from(task, user, p, shape, st, T, arm)[0]
