"""Plant matrices of any fixture through the generic derivation (issue 14).

:func:`fixture_plant_arrays` is :func:`symbolic.plants.plant_arrays` for a
:class:`models.fixtures.Fixture`: the coefficients come from
:func:`symbolic.fixture_derive.decoupled_coefficients` and the per-tick
factors of a uniformly moving reference from
:func:`symbolic.fixture_derive.fixture_rotation_factor`, assembled by the same
shift-register code (``symbolic.plants._assemble``) with the same checks.

Scope (stated, not hidden):

* fixtures whose linearised loop is ``m`` decoupled copies of one scalar
  loop (``B = beta I``: line, plane, point, sphere, a straight tube, the
  paper's two); the matrices are those of one copy, and a coupled fixture
  (a turning tube frame) raises;
* a curved reference whose motion is not uniform (the sine path, a general
  curve) is linearised at its start with the frozen (straight) model, as
  today's ``"path"``; the time-varying analysis is not here;
* the controller elements (force filter, virtual mass, velocity loop) of
  :mod:`symbolic.controller`; the velocity loop not with rotation factors.

The coupled (``m x m``) loop of any fixture is
:func:`symbolic.fixture_mimo.fixture_mimo_arrays`.
"""

from __future__ import annotations

import numpy as np

from . import plants as _plants
from .fixture_derive import decoupled_coefficients, fixture_rotation_factor

__all__ = ["fixture_plant_arrays", "unit_family"]

_CACHE = {}


def unit_family(fixture):
    """``"rcm"`` for an orientation fixture (rad, N m), else ``"path"``."""
    from models.fixtures import Cone

    return "rcm" if isinstance(fixture, Cone) or getattr(fixture, "orientation", False) \
        else "path"


def _derived(fixture, user):
    key = (id(fixture), user)
    got = _CACHE.get(key)
    if got is None or got[0] is not fixture:
        coeff, _ = decoupled_coefficients(fixture, user)
        rot_m = fixture_rotation_factor(fixture, user, "m") if fixture.m == 1 else None
        rot_h = fixture_rotation_factor(fixture, user, "h") \
            if (fixture.m == 1 and user == "human") else None
        got = (fixture, coeff, rot_m, rot_h)
        _CACHE[key] = got
    return got[1:]


def fixture_plant_arrays(fixture, user, *, kind="closed", c, c_tau, k_d, force,
                         servo_period, servo_delay=0.0, sensor_period=None,
                         sensor_latency=0.0, human_gain=0.0, human_delay=0.0,
                         error_scale=1.0, arm_mass=0.0, arm_damping=0.0,
                         arm_stiffness=0.0, lever_arm=0.1, force_filter_hz=None,
                         virtual_mass=0.0, velocity_bandwidth_hz=None):
    """:func:`symbolic.plants.plant_arrays` for a fixture (module docstring).

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    kind, c, c_tau, k_d, force, servo_period, servo_delay, sensor_period, sensor_latency
        As :func:`symbolic.plants.plant_arrays`.
    human_gain, human_delay, error_scale, arm_mass, arm_damping, arm_stiffness, lever_arm
        As :func:`symbolic.plants.plant_arrays` (units of the fixture's
        family: m and N, or rad and N m).
    force_filter_hz, virtual_mass, velocity_bandwidth_hz
        As :func:`symbolic.plants.plant_arrays` (``velocity_bandwidth_hz``
        is refused for a fixture with rotation factors).

    Returns
    -------
    PlantArrays
        Of one of the fixture's ``m`` decoupled copies.

    Raises
    ------
    ValueError
        As :func:`symbolic.plants.plant_arrays`, and for a fixture whose
        error components are coupled (its loop is
        :func:`symbolic.fixture_mimo.fixture_mimo_arrays`).
    """
    if kind not in _plants._KINDS:
        raise ValueError(f"kind={kind!r} is not one of {_plants._KINDS}")
    fam = unit_family(fixture)
    arm = _plants._arm_terms(fam, user, arm_mass, arm_damping, arm_stiffness,
                             lever_arm, servo_period)
    p, shape, st, T, dt = _plants._validate(
        fam, user, c, c_tau, k_d, force, human_gain, error_scale, servo_period,
        servo_delay, sensor_period, sensor_latency, human_delay, arm=arm is not None)
    from .controller import assemble_dynamic, controller_dynamics

    cd = controller_dynamics(force_filter_hz, virtual_mass, velocity_bandwidth_hz,
                             task=fam)
    try:
        coeff, rot_m, rot_h = _derived(fixture, user)
    except ValueError as exc:
        raise ValueError(f"{exc}: its m x m loop is "
                         "symbolic.fixture_mimo.fixture_mimo_arrays") from None
    args = (p["c"], p["c_tau"], p["k_d"], p["force"], p["error_scale"], p["human_gain"])
    be, bm, bh = (np.broadcast_to(np.asarray(b, dtype=float), shape) for b in coeff(*args))
    km = kh = None
    if rot_m is not None:
        d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
        age = d + L * N + np.arange(N)
        km = np.broadcast_to(np.asarray(rot_m(*(a[..., None] for a in args), T, age),
                                        dtype=float), shape + (N,))
        if rot_h is not None:
            kh = np.broadcast_to(np.asarray(rot_h(*args, T, float(d)), dtype=float), shape)
        elif user == "human":
            kh = np.ones(shape)
    Kh = np.broadcast_to(p["human_gain"], shape)
    s = np.broadcast_to(p["error_scale"], shape)
    names = st.state_names()
    with np.errstate(over="ignore", invalid="ignore"):
        if not cd.active:
            A, B, C, D = _plants._assemble(st, T, be, bm, bh, Kh, s, user == "human",
                                           kind, km, kh, arm)
        else:
            if km is not None:
                from .fixture_mimo import _refuse_turning_velocity_loop

                _refuse_turning_velocity_loop(fixture, cd)
            A, B, C, D, names = assemble_dynamic(
                st, T, be, bm, bh, Kh, s, user == "human", kind, km, kh, arm, cd,
                np.broadcast_to(p["c"], shape), np.broadcast_to(p["c_tau"], shape),
                None)
    _plants._check_magnitude(fam, user, (A, B, C), p, dict(
        arm_mass=arm_mass, arm_damping=arm_damping, arm_stiffness=arm_stiffness))
    return _plants.PlantArrays(A, B, C, D, dt, names, st.as_dict(), kind)
