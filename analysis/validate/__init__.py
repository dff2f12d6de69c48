r"""Validation of the exact linear ``k_d`` boundary against the simulator.

For a grid of parameter cases of both tasks and both users,
:func:`validate_boundaries` locates the stability boundary in ``k_d`` of the
*nonlinear* simulator (:func:`models.simulate.simulate` with
``canonical=True``: straight path or exact-rotation cone, the canonical
human, no noise) and compares it with the exact linear boundary of
:func:`analysis.stability.stable_kd_intervals` (the upper end of the stable
piece that contains ``k_d = 0+``).  Nothing of the linear answer is used to
*decide* stability in the simulator; the linear model only plans the
experiment (search bracket, initial error, window, horizon), and a search
whose bracket does not contain a simulated transition is reported as a
failure (infinite disagreement), not silently widened around the expected
value.

Growth criterion (:func:`classify_growth`)
------------------------------------------
The run starts from a small initial error ``e0``.  After a settling part of
``n_settle`` samples (``dt``: the servo tick, or the camera frame for the
path task - the rate of the lifted linear model), the recorded true error is
cut into consecutive windows of ``W`` samples and the RMS envelope
``E_j = rms(e / |e0|)`` of each window is formed.  ``W`` spans at least four
periods of the crossing frequency, so that the envelope of the dominant
oscillatory mode does not ripple.  The growth rate is the least-squares slope
``r`` of ``ln E_j`` against the window centre (per sample; ``r / dt`` in
1/s, comparable with ``ln rho / dt`` of the linear model).  Verdict:

* **unstable** if the member diverged (simulator flag), or ``|e|`` ever
  exceeded ``ceiling * |e0|`` (default 100: the linear range is left
  upwards, see the initial error below), or the envelope is in range and
  ``r > 0``;
* **stable** if an envelope fell below ``floor * |e0|`` (default 1e-4: the
  error decayed by four decades, still two decades above the round-off
  floor of the cone geometry, about 1e-14 rad), or it is in range and
  ``r <= 0``.

Initial error
-------------
The fixture law saturates: the normal velocity of eqs. (8), (11) is
``c (1 - c_tau) F t / (1 + t^2)`` with ``t = g s e`` (path; the cone alike
with ``sin`` of the cone angle), linear only for ``g s |e| << 1``.  Each case
starts at ``e0 = 1e-5 / (g_max s)`` with ``g_max`` the largest gain of its
search, so that ``g s |e| <= 1e-3`` up to the ceiling: the cubic term is
below 1e-6 of the linear one, far below the 2 % target.  Strongly unstable
members leave this range (they end in a saturated limit cycle rather than a
divergence) and are classified by the ceiling.

Horizon
-------
Near the boundary ``g*`` the dominant closed-loop root has modulus
``rho(g) ~ exp(sigma ln(g / g*))`` per sample, with the slope
``sigma = d ln rho / d ln g`` at ``g*`` taken from the linear spectral
radius (central difference, ``g* (1 +/- 1e-3)``).  To resolve a relative
offset ``epsilon`` of the loop gain (``resolution``, default 0.002 = a tenth
of the 2 % target; relative in ``g`` is stricter than relative in ``k_d``:
``dk_d / k_d = (1 - k_d) dg / g``), the envelope of a member at that offset
must change by ``kappa`` (default 1, a factor e) over the measured part:

.. math::

    n_\mathrm{meas} = \left\lceil \frac{\kappa}{\sigma\, \epsilon} \right\rceil ,
    \qquad
    n_\mathrm{settle} = \left\lceil \frac{\ln 10^6}{-\ln \rho_2} \right\rceil ,

where ``rho_2`` is the largest modulus of the other closed-loop roots at
``g*`` (the transients decay by 1e6 before measuring); at least 8 windows
are measured and 2 windows settled.  The cases of one simulate call share
the largest horizon of the group.  ``resolution_g`` in the result is the
resolution reached, ``kappa / (sigma n_meas)``.

Search (bisection generalised to a batched grid)
-------------------------------------------------
Round 0 simulates ``points`` gains log-spaced in ``[g*/gamma, g* gamma]``
(``gamma`` = 1.3); the first unstable point after a stable one brackets the
simulated boundary (a bracket end that is not as required is retried once
with ``gamma^2``).  Round 1 simulates ``points`` gains across that bracket
(the grid spacing shrinks by ``points - 1``), and the boundary is the zero
of the growth rate interpolated linearly in ``ln g`` between the two points
that bracket the transition (regula falsi; if either rate is outside the
linear range, the bracket midpoint).  One :func:`~models.simulate.simulate`
call per round covers all cases of the same task, user and structure (the
timing keywords and ``error_scale``, scalars of the simulator), with the
cases and gains as a 2-D batch.  These groups are independent of each other:
``validate_boundaries(workers=N)`` (``scripts/validate.py --workers``,
default ``min(2, CPU count)``) validates them in ``N`` processes, with the same
result.

Known limit of the linear model: the cone's rotating error frame
------------------------------------------------------------------
The canonical linear model is one-dimensional: the correction commanded
from an error sample acts on that same error.  On the cone the correction is
an angular velocity about the azimuthal direction ``z x n`` of the tool
*when the error was sampled*; the command reaches the joints ``d`` ticks
later, and during the tick it is applied the tool has turned on about the
cone axis at ``omega = c F``.  Only the projection on the current azimuthal
direction corrects the cone angle (the rest moves the tool along the cone),
so the loop gains are multiplied by ``cos(Delta)`` with

.. math::

    \Delta = c F T \left(d + L N + \tfrac{N}{2}\right)

(sample to mid-application: servo delay, latency and the hold; exact to
first order for ``N = 1``, the mean for ``N > 1``).  At the defaults
``Delta = 1 rad/s x 1.5 T = 0.005 rad`` and ``1/cos - 1 = 1.25e-5``; at
2 N m (10 rad/s) with 10 ticks of servo delay ``Delta = 0.35 rad`` and the
simulated boundary lies 6.5 % above the linear one in ``g``.  Each case
records ``Delta`` and the linear boundary with ``a`` and ``h`` scaled by
``cos Delta`` (``kd_linear_rotated``, a diagnosis, not the validated
model); the path is straight in the canonical configuration (``Delta = 0``).
When :mod:`symbolic.plants` itself includes the rotating frame (a probe,
:func:`linear_model_rotates`, compares two cone designs with the same
``c F s`` and different speeds ``c F``), the validated linear boundary
already accounts for it and the diagnosis is skipped (nan).

The full simulator (``model="full"``)
-------------------------------------
The same search runs on the full default models (sine path, joint-space
Euler on the cone, the documented operator with tremor and push variation)
through *twin runs*: every member is simulated twice with the same seed,
once on the reference and once ``e0`` off it, and the growth criterion is
applied to the difference of their errors.  The difference follows the
linearisation of the full simulator about its own forced trajectory (the
operator's tremor and push, the path's curvature), so the criterion and the
search are unchanged.  What the full simulator adds to the linear model is
attributed in :mod:`analysis.full_model`.

On the sine path the loop is periodically time-varying, and each case is
also compared with the Floquet analysis of the simulator's own periodic
orbit (:mod:`analysis.orbit_floquet`: the orbit of the simulator's frame
map by Newton, its monodromy over half a wavelength, the orbit tangent's
multiplier deflated; for the operator at constant push with the push
variation's frozen shift over the measured window, tremor left out): its boundary
``kd_floquet`` and the largest Floquet exponents ``ln rho / period`` at the
simulator's two bracket ends.  A sine-path case is *resolved* when those
exponents agree in sign with the simulator there (< 0 at the stable end,
> 0 at the unstable end: :data:`FLOQUET_CRITERION`); this replaces the
flat-envelope test below for the path (the simulator's growth at a bracket
end is often outside the measured range, i.e. decayed below ``floor`` or
grown above ``ceiling``: decisive, not flat).  The cone keeps the
flat-envelope test.

Excluded cases
--------------
Cases whose linear set has no piece containing ``0+``, whose first piece
reaches ``k_d = 1`` (no boundary below 1), or whose second piece starts
inside the widest search bracket are excluded, each with its reason.

Modules
-------
``cases``
    :class:`ValidationCase`, :func:`validation_cases`: the grid.
``growth``
    :func:`classify_growth`: the growth criterion.
``plan``
    The experiment planned from the linear model (bracket, window, settling,
    horizon); :func:`loop_delay`, :func:`rotation_angle`,
    :func:`linear_model_rotates`.
``runs``
    One batched simulate round; the twin runs' difference.
``floquet_reference``
    The sine path's Floquet reference, :data:`FLOQUET_CRITERION`.
``search``
    :func:`validate_boundaries`, the batched search.
``results``
    :class:`CaseValidation`, :class:`ExcludedCase`, :class:`ValidationResult`.
``output``
    The CSV table (:func:`validation_csv_text`, :func:`write_validation_csv`).
``plot``
    :func:`plot_validation`, :func:`plot_kd_gap`.
``paper``
    The paper's observations explained: :func:`explain_kd_gap`,
    :func:`design_figures`, :data:`PAPER_CHOICES`.

Examples
--------
The growth criterion on a closed form, ``e[k] = rho^k cos(k pi / 3)``:

>>> import numpy as np
>>> k = np.arange(600)
>>> e = 1e-6 * (1.001 ** k * np.cos(k * np.pi / 3))[:, None]
>>> g = classify_growth(e, initial_error=1e-6, settle=24, window=24)
>>> round(float(g.rate[0]), 7), bool(g.unstable[0])
(0.0009995, True)
>>> round(float(np.log(1.001)), 7)
0.0009995
"""

from __future__ import annotations

from .cases import ValidationCase, validation_cases
from .floquet_reference import FLOQUET_CRITERION  # noqa: F401 (documented here)
from .growth import GrowthEstimate, classify_growth
# _num (analysis.full_model) and _record_derivative (tests) are imported from here
from .output import (  # noqa: F401
    _num, read_validation_csv, validation_csv_text, write_validation_csv)
from .paper import (PAPER_CHOICES, DesignFigures, FactorStep, KdGapExplanation, design_figures,
                    explain_kd_gap)
from .plan import linear_model_rotates, loop_delay, rotation_angle
from .plot import plot_kd_gap, plot_validation
from .results import VALIDATION_TARGET, CaseValidation, ExcludedCase, ValidationResult
from .runs import _record_derivative  # noqa: F401
from .search import MAX_SAMPLES, MIN_RESOLUTION, validate_boundaries

__all__ = [
    "VALIDATION_TARGET",
    "ValidationCase",
    "GrowthEstimate",
    "CaseValidation",
    "ExcludedCase",
    "ValidationResult",
    "validation_cases",
    "classify_growth",
    "validate_boundaries",
    "rotation_angle",
    "loop_delay",
    "linear_model_rotates",
    "validation_csv_text",
    "write_validation_csv",
    "read_validation_csv",
    "plot_validation",
    "FactorStep",
    "KdGapExplanation",
    "explain_kd_gap",
    "DesignFigures",
    "design_figures",
    "PAPER_CHOICES",
    "plot_kd_gap",
    "MIN_RESOLUTION",
    "MAX_SAMPLES",
]
