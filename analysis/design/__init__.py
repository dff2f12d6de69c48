r"""Gain design: margin-limited fastest ``k_d``, force-scheduled ``k_d(F)``.

The paper chose ``k_d`` by trial and error (section IV.B).  Two design
rules follow from the linearised loop of :mod:`symbolic.plants`.

The loop gain is proportional to the force
------------------------------------------
``k_d`` enters the loop only through the fixture loop gain

.. math::  a = c\,(1 - c_\tau)\,F\,s\,g, \qquad g = \frac{k_d}{1 - k_d},

(eq. 11 linearised, :func:`symbolic.loop_gains`).  For the path ``F``
enters nowhere else in the error dynamics: the closed-loop matrix depends on
``F`` and ``k_d`` only through the product ``F g`` (tested on
:func:`symbolic.plant_arrays` to 1e-13).  For the cone the plant is
linearised about the moving reference, and each delayed command is turned
by the rotation factor ``kappa(c F T age)`` (:mod:`symbolic.derive`,
within ~1e-4 of 1 at the paper's values): the statements below then hold to
that accuracy, and the checks on the force grid are what the results rest
on.  The fixture loop is ``L_F(z) = a P(z)`` with ``P`` independent of
``F``, hence ``L_F = (F / F_max) L_{F_max}``:

* the (upper) gain margin at force ``F`` is ``GM(F_max) F_max / F``: the
  worst case over a force range is the largest force; a lower gain margin
  (where one exists) is worst at the smallest force;
* phase and delay margins are functions of ``a`` alone but not monotone in
  general, so they are checked on a grid of forces (ends included) and the
  worst force is reported.

:func:`recommend_kd` keeps every requirement at every grid force and, among
those designs, minimises the worst-case settling time of the fixture's error
over the force range (the frozen-force loop's 1 % settling after a step of the
fixture's reference offset, each closed-loop root weighted by its residue, so
a root that ``k_d`` does not move and the loop does not see drops out;
:func:`_settle_radius`).

:func:`kd_schedule` keeps ``a`` constant as the force changes,
``g(F) = a / (c (1 - c_tau) F s)`` and ``k_d(F) = g / (1 + g)``: the
closed-loop matrix, its poles, convergence rate and margins are then the
same at every force (exactly for the path; up to the rotation factor for
the cone), which the result measures (``max_matrix_deviation``,
``max_rho_deviation``).

Closed forms (perfect user, no delays, ``N = 1``)
-------------------------------------------------
``e[k+1] = (1 - T a) e[k]``, ``L(z) = T a / (z - 1)``: ``GM = 2 / (T a)``,
``PM = 90 deg - asin(T a / 2)``, ``rho(F) = |1 - T a(F)|``.  Over
``[F_1, F_2]`` the unconstrained minimax design is ``T (a_1 + a_2) = 2``
(``rho = (F_2 - F_1)/(F_2 + F_1)``); ``GM >= 2`` forces ``T a_2 <= 1``, and
``PM >= phi`` forces ``T a_2 <= 2 cos(phi)``.

Modules
-------
``recommend``
    :func:`recommend_kd`, :class:`KdDesign`: the margin-limited fastest
    ``k_d`` over a force range.
``schedule``
    :func:`kd_schedule`, :class:`ForceSchedule`: ``k_d(F)`` holding the
    fixture loop gain.
``loop``
    the frozen-force loop both evaluate: keywords, closed-loop arrays, loop
    gain per unit ``g``, spectral and settling radius.

Examples
--------
The path with its error sampled every tick and no delays (``N = 1``),
forces 1-4 N: ``GM >= 2`` limits ``T a(F_max) <= 1``, and then
``rho = 1 - T a(F_min) = 0.75``.

>>> T = 1 / 300
>>> d = recommend_kd("path", "perfect", force_range=(1.0, 4.0),
...                  servo_delay=0.0, sensor_period=T, sensor_latency=0.0)
>>> d.feasible, d.binding
(True, 'gain margin')
>>> g = 1 / (T * 0.004 * 0.7 * 4.0 * 22360.679774997898)
>>> abs(d.k_d - g / (1 + g)) < 1e-9, round(d.spectral_radius, 6)
(True, 0.75)
"""

from __future__ import annotations

# the private names are imported from here by analysis.boxdesign,
# analysis.controller_design and the tests
from .loop import _design_keywords, _rho, _settle_radius, _t99  # noqa: F401
from .recommend import (_G_RTOL, _REQ_RTOL, _RHO_FORCES, MAX_FORCES, OBJECTIVE,  # noqa: F401
                        KdDesign, _bracket_limit, _gm_feasible_pieces, _margins_at, _meets,
                        _minimise_rho, _requirements, _watched_limit, recommend_kd)
from .schedule import ForceSchedule, kd_schedule

__all__ = [
    "KdDesign",
    "recommend_kd",
    "ForceSchedule",
    "kd_schedule",
    "MAX_FORCES",
]
