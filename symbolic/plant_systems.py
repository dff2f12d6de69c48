"""The linearised plant as python-control state-space systems:
:func:`closed_loop` and :func:`fixture_loop` (``control`` imported lazily).

Part of :mod:`symbolic.plants` (its module docstring gives the inputs,
outputs and signs); the names are re-exported there.
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (the doctests' np)

from .plant_inputs import _as_task
from .plant_matrices import plant_arrays

__all__ = ["closed_loop", "fixture_loop"]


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
