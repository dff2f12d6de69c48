"""The robot: purely kinematic and velocity-controlled (section II.A).

The Steady Hand robot is modelled as the paper does: a kinematic device whose
input is the endpoint velocity.  Every servo tick of period ``T`` the fixture
law produces a velocity command; the command reaches the joints ``d`` ticks
later (servo delay) and is held over the tick.  Optional non-idealities:

* a first-order velocity loop of time constant ``tau`` (the joint velocity
  follows the command through ``v[k+1] = v[k] + (1 - exp(-T/tau)) (v_cmd -
  v[k])``);
* for the RCM task, how the commanded angular velocity is held over a tick:
  ``"joint"`` (the default: the joint rates ``J(q)^-1 omega`` are computed
  from the current joints and held, i.e. forward Euler in joint space - the
  source of the outward spiral of the paper's Fig. 2) or ``"twist"`` (the
  rotation ``exp(T [omega]x)`` itself is applied, which keeps a rotation
  about the cone axis exactly on the cone; the canonical linear model).

Encoder quantisation belongs to the sensor of the RCM task (the encoders),
see :class:`models.sensors.Sensor`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._checks import WHOLE_RTOL, check_time, whole_multiple
from .params import SERVO_PERIOD

__all__ = ["Robot", "whole_multiple", "WHOLE_RTOL", "JOINT_HOLDS"]

#: How the RCM angular velocity is held over a tick (see the module doc).
JOINT_HOLDS = ("joint", "twist")


def _time(value, name, *, positive):
    return check_time(value, name, positive=positive)


@dataclass(frozen=True)
class Robot:
    """Kinematic velocity-controlled robot (section II.A).

    Parameters
    ----------
    servo_period : float
        Servo period ``T`` (s), > 0.  Default 1/300 s
        (:data:`models.params.SERVO_PERIOD`; the paper does not give it,
        cooperative admittance robots of its generation ran in the 1-10 ms
        range).
    servo_delay : float
        Delay from force and error to applied velocity (s), a whole number
        of ticks ``>= 0``.  Default one tick.
    velocity_lag : float
        Time constant of a first-order velocity loop (s), ``>= 0``; 0 (the
        default) is the ideal velocity-controlled robot of the paper.
        Typical joint velocity loops of such robots: 1-20 ms.
    joint_hold : {"joint", "twist"}
        RCM task only: joint rates held over a tick (forward Euler in joint
        space, the default) or the exact rotation ``exp(T omega)``.

    Examples
    --------
    >>> r = Robot()
    >>> r.delay_ticks, r.lag_alpha
    (1, 1.0)
    """

    servo_period: float = SERVO_PERIOD
    servo_delay: float = SERVO_PERIOD
    velocity_lag: float = 0.0
    joint_hold: str = "joint"

    def __post_init__(self):
        T = _time(self.servo_period, "servo_period", positive=True)
        _time(self.servo_delay, "servo_delay", positive=False)
        _time(self.velocity_lag, "velocity_lag", positive=False)
        whole_multiple(self.servo_delay, T, name="servo_delay",
                       unit_name="servo_period")
        if self.joint_hold not in JOINT_HOLDS:
            raise ValueError(
                f"joint_hold={self.joint_hold!r} is not one of {JOINT_HOLDS}")

    @property
    def delay_ticks(self):
        """Servo delay ``d`` (ticks)."""
        return whole_multiple(self.servo_delay, self.servo_period,
                              name="servo_delay", unit_name="servo_period")

    @property
    def lag_alpha(self):
        """Per-tick update factor of the velocity loop, ``1 - exp(-T/tau)``
        (1 without lag)."""
        if self.velocity_lag == 0:
            return 1.0
        return -math.expm1(-self.servo_period / self.velocity_lag)
