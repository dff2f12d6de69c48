"""Polynomial families several test files build alike."""

from analysis import robust_bnb
from analysis.stability import _design

#: The tick-rate period of :func:`pure_mass_tick_family`, s.
T = 1 / 300


#: The keywords of :func:`pure_mass_tick_family`'s loop (no delays, a pure-mass arm).
PURE_MASS_TICK = dict(sensor_period=T, sensor_latency=0.0, servo_delay=0.0, human_delay=0.0,
                      arm_damping=0.0, arm_stiffness=0.0)


def pure_mass_tick_family():
    """The pure-mass tick-rate path loop over 0.5-1 kg of arm mass
    (test_robust_rotation's): ``(design, box, family)``."""
    d = _design("path", "human", PURE_MASS_TICK, func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 1.0)}
    return d, box, robust_bnb.family("path", "human", d, ("arm_mass",), box)


def arm_mass_family_pair():
    """The path loop with a 2 N s/m, 100 N/m arm over 0.5-1.5 kg of arm mass,
    as the closed form's family and the tick model's (no controller
    element: both exist): ``(closed_form, tick)`` (test_robust_ctrl's and
    test_verified_det's)."""
    from analysis import robust_ctrl

    d = _design("path", "human", dict(arm_damping=2.0, arm_stiffness=100.0), func="test",
                exclude=("k_d",))
    box = {"arm_mass": (0.5, 1.5)}
    return (robust_bnb._Family("path", "human", d, ("arm_mass",), box),
            robust_ctrl._TickFamily("path", "human", d, ("arm_mass",), box))
