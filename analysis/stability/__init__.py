r"""Exact stable sets of the linearised fixture loop in ``k_d`` and other
scalar parameters.

The paper chose ``k_d`` by trial and error (section IV.B) and left "a
thorough stability analysis ... to ground choices such as loop gains" open
(section VI).  This module answers the question for the canonical linear
model of :func:`symbolic.closed_loop`: on which sub-intervals of
``[0, 1)`` is the closed loop asymptotically stable (spectral radius of the
closed-loop matrix < 1)?

Method: D-decomposition
-----------------------
``k_d`` enters the loop only through the fixture loop gain
``a = c (1 - c_tau) F s g`` with ``g = k_d / (1 - k_d)`` (eq. 11
linearised), and the fixture input is one scalar channel, so the (lifted)
closed-loop matrix is affine and of rank one in ``g``:

.. math::

    A(g) = A_0 + g\, u v', \qquad
    \det(zI - A(g)) = \det(zI - A_0)\,\bigl(1 - g\,Q(z)\bigr), \quad
    Q(z) = v'(zI - A_0)^{-1} u .

This is *checked* numerically on the plant matrices (at four gains), not
assumed.  A closed-loop root crosses the unit circle at ``z = e^{jw}`` only
where ``Q(e^{jw})`` is real, including ``w = 0`` and ``w = pi``, and then at
``g = 1/Q(e^{jw})``.  The frequencies are the unit-circle eigenvalues of a
linear pencil of size ``2n + 1`` whose determinant is
``det(zI - A0) det(I - z A0) (Q(z) - Q(1/z))``, polished by Newton's method
on ``Im Q``; the gains are mapped to ``k_d = g / (1 + g)``.  Between two
consecutive crossing values the number of unstable roots is constant, so
each candidate piece is confirmed by the eigenvalues of the plant at its
midpoint, and every finite boundary is located independently by
:func:`scipy.optimize.brentq` on ``spectral radius - 1`` (the two agree to
about 1e-13 in ``k_d``; the result records the largest difference).

The same method runs for any other scalar parameter in which the closed-loop
matrix is affine and of rank one, which is checked numerically on the plant
for every call (on the path: ``force`` and ``error_scale`` always, ``c``,
``c_tau`` and ``human_gain`` when the loop is not lifted, ``N = 1``; on the
RCM cone ``force`` and ``c`` also set the turn ``alpha = c F T`` of the
rotating error frame, :func:`symbolic.derive.rotating_frame`, so they are not
affine there).

Where the parameter is not affine, the cone's closed form of the rotation
factor ``kappa(A) = cos((A + 1/2) alpha) sin(alpha/2) / (alpha/2)`` gives the
characteristic polynomial as an explicit function of ``force`` or ``c``
(``N = 1``, any user; the perfect user at any ``N``), and a *certified* scan
runs (method ``"rouche"``, :mod:`analysis._paramscan`): cells on which
Rouche's theorem proves that no root reaches the unit circle, bisected down
to the tolerance at the boundaries, each run of cells classified by the
plant's eigenvalues.  When the loop is periodic in the parameter (the
perfect user, or ``c`` with the operator: period ``2 pi / (c T)`` in force)
the result gives the pieces of one period and the period; otherwise the
searched range is finite (four rotation periods when the request is
unbounded) and the result says that nothing is claimed above it.  Only
without a closed form (the lifted loop with the operator in ``c``,
``c_tau``, ``human_gain``) does an uncertified eigenvalue grid run (method
``"grid+brentq"``, ``certified=False``, its spacing in ``resolution``, a
finite searched range, a :class:`StabilityWarning`).  Delays
(``servo_delay``, ``sensor_latency``, ``human_delay``) take whole ticks or
frames: they are enumerated exactly (method ``"enumeration"``).

Ends of the pieces: an interior end is a unit-circle crossing (spectral
radius 1) and is open; an end of the range belongs to its piece when the
parameter is admissible there and the loop is stable there
(:attr:`StableSet.closed`; ``k_d = 0`` on the path with the operator:
``[0, 0.1934)``).

Keywords not given take the paper's documented defaults,
:func:`models.params.paper_design` ``(task, user)``.

Modules
-------
``keywords``
    :data:`DESIGN_KEYWORDS`, :data:`MODEL_KEYWORDS`, :data:`SCAN_PARAMETERS`;
    a design's checked keywords and plant.
``results``
    :class:`StableSet`, :class:`Crossing`, :class:`StabilityWarning`.
``continuous``
    A continuous parameter: D-decomposition, certified scan, grid.
``intervals``
    :func:`stable_kd_intervals`, :func:`stable_intervals` (delays
    enumerated), :data:`ARM_CAVEAT`.
``batch``
    :func:`stable_kd_intervals_batch`, :class:`StableKdBatch`.
"""

from __future__ import annotations

# the private names are imported from here by other analysis modules, the
# benchmark and the tests
from .._common import _affine_rank_one  # noqa: F401
from .batch import (StableKdBatch, _family_factor, _kd_bisection_baseline,  # noqa: F401
                    stable_kd_intervals_batch)
from .intervals import ARM_CAVEAT, stable_intervals, stable_kd_intervals
from .keywords import (DESIGN_KEYWORDS, MODEL_KEYWORDS, SCAN_PARAMETERS, _design,  # noqa: F401
                       _plant)
from .results import Crossing, StabilityWarning, StableSet

__all__ = [
    "ARM_CAVEAT",
    "Crossing",
    "StableSet",
    "StableKdBatch",
    "StabilityWarning",
    "stable_kd_intervals",
    "stable_intervals",
    "stable_kd_intervals_batch",
    "DESIGN_KEYWORDS",
    "MODEL_KEYWORDS",
    "SCAN_PARAMETERS",
]
