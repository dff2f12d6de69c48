r"""Certified designs against operators of their class in the nonlinear
simulator (issue 13, "Validate both").

Two campaigns, each on the canonical straight path (``models.simulate``,
``canonical=True``: the operator sees the true error, no tremor or noise),
from a small initial error (the certificates are local: with an arm the
law's basin is about 1e-4 m at 1 kg, ``analysis.stability.ARM_CAVEAT``):

:func:`validate_box`
    The robust set of an arm box (:func:`analysis.stable_kd_intervals` with
    ranges; certified by the Edge Theorem for the tick-rate loop) at a
    ``k_d`` inside its upper end, against operators drawn from the box:
    every vertex, random interior points, and operators that vary in time
    within the box (:class:`models.operators.ArmSchedule`): piecewise
    constant switching between random points, slow sinusoidal drift, and
    random jumps between vertices every few ticks, and the periodic
    switching between two vertices that grows fastest in the linear tick
    model (:func:`worst_switching`, a lower bound on the joint spectral
    radius; 28 pairs x 36 dwell patterns of 1-60 ticks).  The arm has the
    paper-compatible timing (``timing="tick"``), the one the linear model
    and the certificate cover.  Outside the set (``k_d`` above its upper
    end) the worst operator of the result (``.worst``) is run.  The
    certificate covers each *frozen* operator (LTI); a time-varying one is
    not covered by it, and what the runs show is reported as measured.

:func:`validate_passive`
    A design certified by :func:`analysis.passivity` (the hand port
    positive real: coupled-stable with every LTI positive-real operator at
    the servo rate) against random positive-real impedances
    (:class:`models.operators.Impedance`: backward-Euler sums of 1-3
    mass/spring/damper/Maxwell/inerter branches, and Cayley transforms
    ``R (1 + G)/(1 - G)`` of random bounded-real ``G`` of order 1-3,
    biproper), acting on the current tick's motion (servo timing; with no
    servo delay the simulator solves for each tick's hand velocity).
    Outside (``k_d`` just above ``kd_max``) the worst operator found by a
    search over mass-damper and spring-damper impedances (largest spectral
    radius of the linear port closed with it) is run.  Each random
    operator's linear closed loop (port and operator) is computed too.

The measure of a run is the ratio of the largest ``|e|`` over its last
fifth to that over its first fifth (``late/early``; below 1 decays, above
1 grows; a member that diverges counts as ``inf``).

Modules: the box campaign is :mod:`analysis.operator_box`, the passive one
:mod:`analysis.operator_passive`, the result and the measure they share
:mod:`analysis.operator_result`; this module is their public face.
"""

from __future__ import annotations

# the private names are imported from here by the tests
from .operator_box import DEFAULT_BOX, box_schedules, validate_box, worst_switching
from .operator_passive import (PASSIVE_DESIGNS, _tustin_like, coupled_radius,  # noqa: F401
                               random_passive_impedances, servo_operator_plant,
                               validate_passive, worst_passive_operator)
from .operator_result import OperatorValidation, late_early_ratio

__all__ = ["OperatorValidation", "validate_box", "validate_passive", "box_schedules",
           "random_passive_impedances", "coupled_radius", "worst_passive_operator",
           "worst_switching", "servo_operator_plant",
           "late_early_ratio", "DEFAULT_BOX", "PASSIVE_DESIGNS"]
