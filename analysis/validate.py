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
cases and gains as a 2-D batch.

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

import csv
import functools
import io
import math
import os
import time as _time
from dataclasses import dataclass, field

import numpy as np

from models.params import CONTROLLER_KEYWORDS, TASKS, USERS, paper_design

from ._common import _g_from_kd, _kd_from_g, _spectral_radius
from .stability import DESIGN_KEYWORDS, stable_kd_intervals_batch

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

#: Longest horizon (samples) of :func:`validate_boundaries`: five times the
#: default 40 000.  Every simulate call records the error of every case and
#: gain over the horizon (8 bytes a sample, twice for the full model's
#: twins): 12 gains x 16 cases x 200 000 samples is 300-600 MB, and at the
#: paper's 300 Hz the horizon is 11 minutes of simulated motion, longer
#: than any trial.  ``max_samples=1e9`` (terabytes) is refused.
MAX_SAMPLES = 200_000

#: Finest ``resolution`` of :func:`validate_boundaries`.  The horizon that
#: resolves a relative loop-gain offset ``r`` is ``kappa / (sigma r)``
#: samples, ``sigma`` the growth-rate sensitivity (per sample); at
#: ``r = 1e-6`` and ``kappa = 1`` it is ``1e6 / sigma``, past
#: :data:`MAX_SAMPLES` for every ``sigma < 5`` (the paper's designs: 0.01 to
#: 1), so a finer resolution only runs every case at the cap: the result
#: cannot resolve it (``resolution_g`` reports what was resolved).
MIN_RESOLUTION = 1e-6

#: The issue's agreement target: relative disagreement in ``k_d`` <= 2 %.
VALIDATION_TARGET = 0.02

#: Keywords of a case (the design keywords without ``k_d``).
_CASE_KEYWORDS = tuple(k for k in DESIGN_KEYWORDS if k != "k_d")

#: Keywords that are batch arrays in the simulator (the others fix the
#: structure of a simulate call).
_BATCH_KEYWORDS = ("c", "c_tau", "force", "human_gain")

#: Transients must decay by this factor before the growth is measured.
_SETTLE_DECAY = 1e6

#: Envelope of the linear range above the initial error: ``g s |e0|``.
_E0_GSE = 1e-5


# --------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class ValidationCase:
    """One parameter case: a task, a user and keywords off the defaults.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    params : tuple of (str, float)
        Keywords of :func:`symbolic.closed_loop` (SI units, ``k_d``
        excluded) that differ from :func:`models.params.paper_design`.
    label : str
        Short description (``"servo_delay=3T"``).

    Examples
    --------
    >>> case = ValidationCase.make("path", "perfect", force=4.0)
    >>> case.design()["force"], case.design()["sensor_latency"] == 1 / 30
    (4.0, True)
    """

    task: str
    user: str
    params: tuple = ()
    label: str = ""

    def __post_init__(self):
        if self.task not in TASKS:
            raise ValueError(f"task={self.task!r} is not one of {TASKS}")
        if self.user not in USERS:
            raise ValueError(f"user={self.user!r} is not one of {USERS}")
        params = tuple(sorted((str(k), float(v)) for k, v in dict(self.params).items()
                              if v is not None))
        for key, _ in params:
            if key not in _CASE_KEYWORDS + CONTROLLER_KEYWORDS:
                raise TypeError(
                    f"ValidationCase got an unexpected keyword argument {key!r} "
                    f"(allowed: {', '.join(_CASE_KEYWORDS)}; k_d is searched)")
        object.__setattr__(self, "params", params)
        if not self.label:
            object.__setattr__(self, "label", ", ".join(
                f"{k}={v:g}" for k, v in params) or "defaults")

    @classmethod
    def make(cls, task, user, *, label="", **params):
        """A case from keywords (``force=4.0``, ``servo_delay=3 / 300``)."""
        return cls(task, user, tuple(params.items()), label)

    def design(self):
        """All keywords of the model except ``k_d`` (defaults filled in)."""
        d = paper_design(self.task, self.user)
        d.pop("k_d")
        d.update(dict(self.params))
        return d

    def structure(self):
        """The keywords that are scalars in one simulate call."""
        d = self.design()
        return tuple((k, d[k]) for k in _CASE_KEYWORDS + CONTROLLER_KEYWORDS
                     if k not in _BATCH_KEYWORDS and k in d)


def validation_cases(grid="full"):
    """The validation grid: cases of both tasks and both users.

    Parameters
    ----------
    grid : {"full", "coarse"}
        ``"coarse"``: 10 cases (the four defaults and one or two variations
        each, for the tests).  ``"full"``: variations of force, ``c_tau``,
        servo delay, servo period, camera latency, human gain and delay, and
        the error unit around the defaults (220 cases), and three cases the
        validation must exclude (``c_tau = 1``; two stable pieces).

    Returns
    -------
    tuple of ValidationCase

    Notes
    -----
    The cone's default boundary is ``k_d = 300/301 = 0.9967`` (one tick of
    servo delay, ``T a < 1``); there a relative disagreement in ``k_d`` is a
    weak test (``dk_d / k_d = (1 - k_d) dg / g``).  The grid therefore also
    measures the cone's error in degrees (``error_scale = 180/pi``), with
    more servo delay (3 and 10 ticks), a slower servo (100 Hz) and larger
    torques, which bring the boundary down to ``k_d`` = 0.07-0.84; the result
    reports the disagreement in the loop gain ``g`` as well.

    Examples
    --------
    >>> len(validation_cases("coarse")), len(validation_cases("full"))
    (10, 223)
    """
    T = 1.0 / 300.0
    deg = 180.0 / math.pi
    mk = ValidationCase.make
    if grid == "coarse":
        return (
            mk("path", "perfect"),
            mk("path", "perfect", force=4.0),
            mk("path", "perfect", sensor_latency=0.0, c_tau=0.0),
            mk("path", "human"),
            mk("path", "human", human_gain=1000.0, c_tau=0.6),
            mk("rcm", "perfect"),
            mk("rcm", "perfect", error_scale=deg, servo_delay=3 * T),
            mk("rcm", "perfect", error_scale=deg, servo_delay=3 * T, force=0.5),
            mk("rcm", "human"),
            mk("rcm", "human", error_scale=deg),
        )
    if grid != "full":
        raise ValueError(f"grid={grid!r} is not one of ('full', 'coarse')")
    out = []
    frame = 1.0 / 30.0
    # path, perfect user: servo delay x camera latency x force x c_tau
    for sd in (0.0, T, 3 * T):
        for lat in (0.0, frame, 2 * frame):
            for F in (1.0, 2.0, 4.0):
                for ct in (0.0, 0.3, 0.6):
                    out.append(mk("path", "perfect", servo_delay=sd,
                                  sensor_latency=lat, force=F, c_tau=ct))
    # slower servo (150 Hz: 5 ticks a frame), one tick of delay
    for F in (1.0, 2.0, 4.0):
        out.append(mk("path", "perfect", servo_period=2 * T, servo_delay=2 * T,
                      force=F))
    # path, human: human delay x camera latency x human gain x c_tau x force
    for hd in (0.1, 0.15, 0.25):
        for lat in (0.0, frame):
            for Kh in (100.0, 300.0, 1000.0):
                for ct in (0.3, 0.6):
                    for F in (2.0, 4.0):
                        out.append(mk("path", "human", human_delay=hd,
                                      sensor_latency=lat, human_gain=Kh,
                                      c_tau=ct, force=F))
    # cone, perfect user: error unit x servo delay x torque x c_tau
    for es in (1.0, deg):
        for sd in (T, 3 * T, 10 * T):
            for F in (0.2, 0.5, 2.0):
                for ct in (0.0, 0.3):
                    out.append(mk("rcm", "perfect", error_scale=es,
                                  servo_delay=sd, force=F, c_tau=ct))
    # slower servo (100 Hz), one tick of delay
    for es in (1.0, deg):
        for F in (0.2, 2.0):
            out.append(mk("rcm", "perfect", servo_period=3 * T,
                          servo_delay=3 * T, sensor_period=3 * T,
                          error_scale=es, force=F))
    # cone, human: human delay x error unit x human gain x c_tau
    for hd in (0.1, 0.15, 0.25):
        for es in (1.0, deg):
            for Kh in (0.2, 1.0):
                for ct in (0.3, 0.6):
                    out.append(mk("rcm", "human", human_delay=hd,
                                  error_scale=es, human_gain=Kh, c_tau=ct))
    # cases the validation must exclude, with their reasons
    out.append(mk("path", "human", c_tau=1.0, label="c_tau=1 (no fixture loop)"))
    out.append(mk("rcm", "human", c_tau=1.0, label="c_tau=1 (no fixture loop)"))
    out.append(mk("rcm", "human", human_gain=3.4, c_tau=0.6,
                  label="two stable pieces"))
    return tuple(out)


# --------------------------------------------------------------------------
# growth criterion
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class GrowthEstimate:
    """Verdict of the growth criterion for a batch of runs.

    Attributes
    ----------
    rate : ndarray
        Least-squares slope of ``ln`` of the windowed RMS envelope over the
        measured part (per sample); nan where the envelope left the range.
    unstable : ndarray of bool
        The verdict (see the module docstring).
    in_range : ndarray of bool
        The envelope stayed within ``[floor, ceiling] * |e0|`` and the run
        did not diverge: ``rate`` is a linear-regime measurement.
    reason : ndarray of str
        ``"diverged"``, ``"ceiling"``, ``"floor"`` or ``"rate"``.
    """

    rate: np.ndarray
    unstable: np.ndarray
    in_range: np.ndarray
    reason: np.ndarray


def classify_growth(errors, *, initial_error, settle, window, floor=1e-4,
                    ceiling=1e2, diverged=None):
    """Classify runs as growing or decaying from their error envelope.

    Parameters
    ----------
    errors : array_like, shape (n, ...)
        Error samples (any unit), time first, one sample per ``dt``.
    initial_error : float or array_like
        ``e0`` (same unit), broadcast with the batch axes ``...``; nonzero.
    settle : int
        Samples skipped before measuring (>= 0).
    window : int
        Samples per RMS window (>= 1); at least two windows must fit after
        ``settle``.
    floor, ceiling : float
        Envelope range relative to ``|e0|`` (0 < floor < 1 < ceiling).
    diverged : array_like of bool, optional
        The simulator's divergence flag (batch shape).

    Returns
    -------
    GrowthEstimate

    Raises
    ------
    ValueError
        For arguments out of range (named).

    Examples
    --------
    >>> import numpy as np
    >>> k = np.arange(400)[:, None]
    >>> e = 1e-6 * np.array([0.99, 1.0, 1.01]) ** k
    >>> g = classify_growth(e, initial_error=1e-6, settle=0, window=10)
    >>> g.unstable.tolist(), g.reason.tolist()
    ([False, False, True], ['rate', 'rate', 'rate'])
    """
    e = np.asarray(errors, dtype=float)
    if e.ndim < 1:
        raise ValueError(f"errors of shape {e.shape} must have a time axis")
    n = e.shape[0]
    for name, v, lo in (("settle", settle, 0), ("window", window, 1)):
        if isinstance(v, bool) or int(v) != v or v < lo:
            raise ValueError(f"{name}={v!r} must be an integer >= {lo}")
    settle, window = int(settle), int(window)
    n_w = (n - settle) // window
    if n_w < 2:
        raise ValueError(
            f"window={window} and settle={settle} leave {n_w} windows in {n} "
            f"samples (at least 2 are needed)")
    if not (0.0 < floor < 1.0):
        raise ValueError(f"floor={floor!r} is outside (0, 1)")
    if not (1.0 < ceiling < math.inf):
        raise ValueError(f"ceiling={ceiling!r} is outside (1, inf)")
    e0 = np.abs(np.broadcast_to(np.asarray(initial_error, dtype=float), e.shape[1:]))
    if np.any(~np.isfinite(e0)) or np.any(e0 == 0):
        raise ValueError("initial_error must be finite and nonzero")
    x = e / e0
    finite = np.all(np.isfinite(x), axis=0)
    x = np.where(np.isfinite(x), x, 0.0)
    peak = np.max(np.abs(x), axis=0)
    blocks = x[settle:settle + n_w * window].reshape((n_w, window) + x.shape[1:])
    # RMS of |x| <= peak <= ceiling: no overflow; tiny values: guarded log
    env = np.sqrt(np.mean(blocks * blocks, axis=1))
    low = np.min(env, axis=0)
    y = np.log(np.maximum(env, 1e-300))
    t = (np.arange(n_w) + 0.5) * window
    t = (t - t.mean()).reshape((n_w,) + (1,) * (y.ndim - 1))
    rate = np.sum(t * (y - y.mean(axis=0)), axis=0) / np.sum(t * t)
    div = np.zeros(e.shape[1:], bool) if diverged is None else \
        np.broadcast_to(np.asarray(diverged, dtype=bool), e.shape[1:])
    div = div | ~finite
    above = peak > ceiling
    below = low < floor
    in_range = ~(div | above | below)
    unstable = div | above | (in_range & (rate > 0))
    reason = np.where(div, "diverged", np.where(above, "ceiling",
                                                 np.where(below, "floor", "rate")))
    return GrowthEstimate(rate=np.where(in_range, rate, np.nan),
                          unstable=np.asarray(unstable), in_range=np.asarray(in_range),
                          reason=np.asarray(reason))


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class CaseValidation:
    """Linear and simulated boundary of one case.

    Attributes
    ----------
    case : ValidationCase
    linear_boundary : float
        Exact linear ``k_d`` boundary (upper end of the piece containing 0+).
    simulated_boundary : float
        The simulator's boundary (nan if no transition was found).
    bracket : (float, float)
        Simulated ``k_d`` bracket of the final round (stable, unstable).
    rel_disagreement : float
        ``|k_sim - k_lin| / k_lin`` (inf if no transition was found).
    rel_disagreement_g : float
        The same for the loop-gain factor ``g = k_d / (1 - k_d)``.
    estimate : str
        ``"interpolated"`` (zero of the growth rate), ``"midpoint"``
        (bracket midpoint) or ``"failed"``.
    horizon_s, settle_s : float
        Simulated time and its settling part (s).
    dt : float
        Sample time of the error record and the linear model (s).
    window : int
        RMS window (samples).
    initial_error : float
        ``e0`` (m or rad).
    sigma : float
        ``d ln rho / d ln g`` at the linear boundary (per sample).
    rho2 : float
        Largest modulus of the other closed-loop roots at the boundary.
    crossing_angle : float
        Angle of the crossing root ``z = e^{j theta}`` (rad).
    resolution_g : float
        Relative loop-gain offset resolved by the horizon,
        ``kappa / (sigma n_meas)``.
    rate_sim, rate_lin : (float, float)
        Growth rates (1/s) at the two bracket ends: simulated (the criterion's
        slope) and linear (``ln rho / dt``), an independent check.
    n_pieces : int
        Stable pieces of the linear set.
    rotation_angle : float
        Cone: ``Delta = c F T (d + L N + N/2)`` (rad), the turn of the error
        frame between error sample and applied correction; 0 for the path.
    linear_boundary_rotated : float
        The linear boundary with the loop gains ``a``, ``h`` scaled by
        ``cos(rotation_angle)`` (nan if that set has no boundary below 1).
    rel_disagreement_rotated : float
        ``|k_sim - k_rot| / k_rot``.
    note : str
    resolved : bool
        Full simulator, sine path: True when the Floquet exponents at the
        bracket ends agree in sign with the simulator there
        (:data:`FLOQUET_CRITERION`).  Full simulator, cone: False when the
        growth rates at both bracket ends are below 1 % of the linear
        model's there (a flat envelope, see ``_UNRESOLVED``).
    floquet_boundary : float
        Sine path, full simulator: the Floquet boundary (upper end of the
        first stable piece of :mod:`analysis.floquet`; nan otherwise).
    rel_disagreement_floquet : float
        ``|k_sim - k_floquet| / k_floquet``.
    rate_floquet : (float, float)
        Largest Floquet exponents (1/s) at the bracket ends.
    no_transition : str
        When the search found no transition: ``"stable"`` (stable at every
        gain of the widest bracket) or ``"unstable"`` (unstable at its
        lowest gain); ``""`` otherwise.
    """

    case: ValidationCase
    linear_boundary: float
    simulated_boundary: float
    bracket: tuple
    rel_disagreement: float
    rel_disagreement_g: float
    estimate: str
    horizon_s: float
    settle_s: float
    dt: float
    window: int
    initial_error: float
    sigma: float
    rho2: float
    crossing_angle: float
    resolution_g: float
    rate_sim: tuple
    rate_lin: tuple
    n_pieces: int = 1
    rotation_angle: float = 0.0
    linear_boundary_rotated: float = math.nan
    rel_disagreement_rotated: float = math.nan
    note: str = ""
    resolved: bool = True
    no_transition: str = ""
    floquet_boundary: float = math.nan
    rel_disagreement_floquet: float = math.nan
    rate_floquet: tuple = (math.nan, math.nan)


@dataclass(frozen=True)
class ExcludedCase:
    """A case left out of the comparison, and why."""

    case: ValidationCase
    reason: str
    intervals: tuple = ()


@dataclass(frozen=True)
class ValidationResult:
    """Simulated against linear ``k_d`` boundaries over a grid of cases.

    Attributes
    ----------
    cases : tuple of CaseValidation
    excluded : tuple of ExcludedCase
    max_rel_disagreement : float
        Largest ``|k_sim - k_lin| / k_lin`` over the validated cases (the
        issue's measure; target <= :data:`VALIDATION_TARGET`).
    max_rel_disagreement_g : float
        Largest relative disagreement of the loop-gain factor ``g``.
    max_rel_disagreement_rotated : float
        Largest ``k_d`` disagreement with the rotation-scaled linear
        boundary (the diagnosis of the cone's rotating error frame; over
        the cases where it was computed).
    linear_model_rotates : bool
        :func:`linear_model_rotates`: the validated linear model includes
        the cone's rotating error frame (then the diagnosis is skipped).
    model : str
        ``"canonical"`` or ``"full"`` (the simulator validated, see
        :func:`validate_boundaries`).
    max_horizon_s : float
        Longest simulated time of a case (s).
    method : str
        Search method (see the module docstring).
    criterion : str
        Growth criterion, one line.
    settings : dict
        ``resolution``, ``kappa``, ``points``, ``gamma``, ``floor``,
        ``ceiling``, ``settle_decay``, ``e0_gse``.
    n_simulate_calls : int
        Batched simulate calls.
    n_member_ticks : int
        Simulated robot ticks summed over all members.
    elapsed_s : float
        Wall-clock time of the validation (s).
    """

    cases: tuple
    excluded: tuple
    max_rel_disagreement: float
    max_rel_disagreement_g: float
    max_rel_disagreement_rotated: float
    max_horizon_s: float
    method: str
    criterion: str
    linear_model_rotates: bool = False
    model: str = "canonical"
    settings: dict = field(default_factory=dict)
    n_simulate_calls: int = 0
    n_member_ticks: int = 0
    elapsed_s: float = math.nan

    @property
    def worst(self):
        """The validated case with the largest ``k_d`` disagreement."""
        return max(self.cases, key=lambda c: c.rel_disagreement) if self.cases else None

    def summary(self):
        """JSON-friendly summary (floats, strings, lists)."""
        w = self.worst
        by = {}
        for c in self.cases:
            key = f"{c.case.task}/{c.case.user}"
            d = by.setdefault(key, {"n_cases": 0, "max_rel_disagreement": 0.0,
                                    "max_rel_disagreement_g": 0.0,
                                    "max_rel_disagreement_rotated": 0.0,
                                    "kd_linear_range": [math.inf, -math.inf]})
            d["n_cases"] += 1
            d["max_rel_disagreement"] = max(d["max_rel_disagreement"], c.rel_disagreement)
            d["max_rel_disagreement_g"] = max(d["max_rel_disagreement_g"],
                                              c.rel_disagreement_g)
            if not math.isnan(c.rel_disagreement_rotated):
                d["max_rel_disagreement_rotated"] = max(d["max_rel_disagreement_rotated"],
                                                        c.rel_disagreement_rotated)
            d["kd_linear_range"] = [min(d["kd_linear_range"][0], c.linear_boundary),
                                    max(d["kd_linear_range"][1], c.linear_boundary)]
        lin = [c for c in self.cases if math.isfinite(c.simulated_boundary)
               and c.resolved]
        return {
            "model": self.model,
            "n_unresolved": sum(not c.resolved for c in self.cases),
            "n_floquet": sum(math.isfinite(c.rate_floquet[0]) for c in self.cases),
            "n_resolved_by_floquet": sum(c.resolved and math.isfinite(c.rate_floquet[0])
                                         for c in self.cases),
            "max_rel_disagreement_floquet": max(
                (c.rel_disagreement_floquet for c in self.cases
                 if math.isfinite(c.rel_disagreement_floquet)), default=math.nan),
            "n_floquet_within_1pct": sum(c.rel_disagreement_floquet <= 0.01
                                         for c in self.cases
                                         if math.isfinite(c.rel_disagreement_floquet)),
            "floquet_criterion": FLOQUET_CRITERION,
            "max_rel_disagreement_resolved": max(
                (c.rel_disagreement for c in lin), default=math.nan),
            # one-sided: the simulator unstable below the linear boundary
            # (the linear bound not conservative), and the cases whose
            # search found the simulator stable (or unstable) over the
            # whole bracket
            "max_nonconservative": max(
                (max(0.0, (c.linear_boundary - c.simulated_boundary) / c.linear_boundary)
                 for c in lin), default=math.nan),
            "n_simulated_above_linear": sum(c.simulated_boundary > c.linear_boundary
                                            for c in lin),
            "n_stable_over_bracket": sum(c.no_transition == "stable"
                                         for c in self.cases),
            "n_unstable_over_bracket": sum(c.no_transition == "unstable"
                                           for c in self.cases),
            "max_rel_disagreement": self.max_rel_disagreement,
            "max_rel_disagreement_g": self.max_rel_disagreement_g,
            "max_rel_disagreement_rotated": self.max_rel_disagreement_rotated,
            "linear_model_rotates": self.linear_model_rotates,
            "max_rotation_angle_rad": max((c.rotation_angle for c in self.cases),
                                          default=0.0),
            "target": VALIDATION_TARGET,
            "within_target": bool(self.max_rel_disagreement <= VALIDATION_TARGET),
            "n_cases": len(self.cases),
            "n_excluded": len(self.excluded),
            "n_interpolated": sum(c.estimate == "interpolated" for c in self.cases),
            "over_target": [{"task": c.case.task, "user": c.case.user,
                             "label": c.case.label, "rel_disagreement": c.rel_disagreement,
                             "rotation_angle_rad": c.rotation_angle,
                             "rel_disagreement_rotated": c.rel_disagreement_rotated}
                            for c in self.cases if c.rel_disagreement > VALIDATION_TARGET],
            "excluded": [{"task": x.case.task, "user": x.case.user,
                          "label": x.case.label, "reason": x.reason}
                         for x in self.excluded],
            "worst_case": None if w is None else {
                "task": w.case.task, "user": w.case.user, "label": w.case.label,
                "kd_linear": w.linear_boundary, "kd_simulated": w.simulated_boundary},
            "by_task_user": by,
            "max_horizon_s": self.max_horizon_s,
            "n_simulate_calls": self.n_simulate_calls,
            "n_member_ticks": self.n_member_ticks,
            "elapsed_s": self.elapsed_s,
            "method": self.method,
            "criterion": self.criterion,
            "settings": dict(self.settings),
        }


# --------------------------------------------------------------------------
# planning from the linear model
# --------------------------------------------------------------------------
def _plant_A(task, user, scalars, arrays, k_d):
    import symbolic

    kw = dict(scalars)
    kw.update(arrays)
    return symbolic.plant_arrays(task, user, kind="closed", k_d=k_d, **kw)


def _plan(task, user, scalars, arrays, kd_star, *, resolution, kappa, max_samples):
    """Per case: dt, window, settle, n_meas, sigma, rho2, theta."""
    pa = _plant_A(task, user, scalars, arrays, kd_star)
    dt = pa.dt
    ev = np.linalg.eigvals(pa.A)                          # (n_case, n)
    mod = np.abs(ev)
    order = np.argsort(-mod, axis=-1)
    ev_s = np.take_along_axis(ev, order, axis=-1)
    mod_s = np.take_along_axis(mod, order, axis=-1)
    theta = np.abs(np.angle(ev_s[:, 0]))
    pair = (theta > 1e-8) & (theta < math.pi - 1e-8)
    drop = np.where(pair, 2, 1)
    nst = mod_s.shape[-1]
    rho2 = np.where(drop < nst, mod_s[np.arange(mod_s.shape[0]), np.minimum(drop, nst - 1)], 0.0)
    g = _g_from_kd(kd_star)
    h = 1e-3
    rp = _spectral_radius(_plant_A(task, user, scalars, arrays, _kd_from_g(g * (1 + h))).A)
    rm = _spectral_radius(_plant_A(task, user, scalars, arrays, _kd_from_g(g * (1 - h))).A)
    sigma = (np.log(rp) - np.log(rm)) / (math.log1p(h) - math.log1p(-h))
    period = np.where(theta > 1e-8, 2 * math.pi / np.maximum(theta, 1e-300), 0.0)
    window = np.maximum(np.ceil(4 * period), 8).astype(int)
    with np.errstate(divide="ignore"):
        n_settle = np.where(rho2 > 0, np.ceil(math.log(_SETTLE_DECAY)
                                              / -np.log(np.minimum(rho2, 1 - 1e-12))), 0)
    n_settle = np.maximum(n_settle, 2 * window)
    n_meas = np.maximum(np.ceil(kappa / (np.maximum(sigma, 1e-300) * resolution)), 8 * window)
    # cap (documented in the result through resolution_g)
    n_settle = np.minimum(n_settle, max_samples // 4).astype(int)
    n_meas = np.minimum(n_meas, max_samples - n_settle).astype(int)
    return dict(dt=dt, window=window, settle=n_settle, meas=n_meas, sigma=sigma,
                rho2=rho2, theta=theta)


#: A full-simulator case whose growth rates at both bracket ends are below
#: this fraction of the linear model's there is *unresolved*: its twin
#: difference has settled on a neutral mode (the phase along the curved
#: path) and the envelope is flat, so the crossing is not measured.
_FLAT = 0.01
_UNRESOLVED = ("unresolved: flat envelope at both bracket ends (below 1 % of "
               "the linear rates; the neutral phase mode along the path)")


def _curvature_windows(plan, arrays, max_samples):
    """The plan of a full-simulator case on the sine path, with windows of
    whole curvature periods.

    Along the sine the loop is periodically time-varying (the curvature
    ``|kappa|`` repeats every half wavelength), and the twin difference's
    envelope is modulated at that period.  An RMS window of a whole number
    ``q`` of periods ``P = arc(lambda / 2) / (c F)`` (the tool moves at
    ``c F`` along the path; ``P`` in samples, rounded up) averages the
    modulation out, so the least-squares slope measures the growth per
    period (the Floquet exponent) rather than where the horizon cuts the
    cycle.  Settling and measuring keep at least 2 and 8 such windows,
    within ``max_samples``.
    """
    from models.tasks import SinePath

    geom = SinePath()
    arc = float(geom.arc_length(0.0, geom.wavelength / 2.0))
    dt = plan["dt"]
    speed = np.asarray(arrays["c"], dtype=float) * np.asarray(arrays["force"], dtype=float)
    P = np.ceil(arc / (speed * dt)).astype(int)
    W = P * np.maximum(1, np.ceil(plan["window"] / P)).astype(int)
    settle = np.minimum(np.maximum(plan["settle"], 2 * W), max_samples // 4)
    meas = np.minimum(np.maximum(plan["meas"], 8 * W), max_samples - settle)
    meas = np.maximum(meas, np.minimum(2 * W, max_samples - settle))
    W = np.minimum(W, meas // 2)
    return dict(plan, window=W.astype(int), settle=settle.astype(int),
                meas=meas.astype(int), curvature_period=P)


# --------------------------------------------------------------------------
# the validation
# --------------------------------------------------------------------------
def loop_delay(design):
    """Mean age of the error information when the correction acts (s).

    ``tau = T (d + L N + N/2)``: servo delay ``d`` ticks, camera latency
    ``L`` frames of ``N`` ticks, and the mean of the frame hold and of the
    tick's integration (``(N - 1)/2 + 1/2`` ticks).  For an integrating loop
    ``a / s`` with a pure delay ``tau`` the critical loop gain is
    ``a* = pi / (2 tau)`` (phase ``-pi/2 - w tau = -pi`` at ``|L| = 1``),
    the continuous-time approximation of the exact discrete boundary.

    Parameters
    ----------
    design : dict
        ``servo_period``, ``servo_delay``, ``sensor_period``,
        ``sensor_latency`` (s).

    Returns
    -------
    float

    Examples
    --------
    >>> from models.params import paper_design
    >>> round(loop_delay(paper_design("path", "human")) * 1e3, 3)  # ms
    53.333
    >>> round(loop_delay(paper_design("rcm", "perfect")) * 1e3, 3)
    5.0
    """
    T = float(design["servo_period"])
    d = round(float(design["servo_delay"]) / T)
    N = round(float(design["sensor_period"]) / T)
    L = round(float(design["sensor_latency"]) / float(design["sensor_period"]))
    return T * (d + L * N + 0.5 * N)


def rotation_angle(task, design):
    """Turn of the cone's error frame from error sample to correction (rad).

    ``Delta = c F tau`` with ``tau`` = :func:`loop_delay` ``= T (d + L N +
    N/2)`` for the cone (see the module docstring), 0 for the (straight)
    path.

    Examples
    --------
    >>> from models.params import paper_design
    >>> round(rotation_angle("rcm", paper_design("rcm", "perfect")), 6)
    0.005
    """
    if task == "path":
        return 0.0
    return float(design["c"]) * float(design["force"]) * loop_delay(design)


@functools.lru_cache(maxsize=None)
def linear_model_rotates():
    """True if :mod:`symbolic.plants` includes the cone's rotating frame.

    Probe: two cone designs with the same ``c F s`` (so the same loop gain
    per unit ``g``) and speeds ``c F`` of 10 and 1 rad/s, with 10 ticks of
    servo delay; a 1-D model gives them the same boundary ``g*``, a model
    with the rotating error frame boundaries about 6 % apart.

    Returns
    -------
    bool
    """
    b = stable_kd_intervals_batch("rcm", "perfect", servo_delay=10 * paper_design(
        "rcm", "perfect")["servo_period"], force=np.array([2.0, 0.2]),
        error_scale=np.array([1.0, 10.0]))
    g = [_g_from_kd(_first_upper(tuple(p))) for p in b.intervals]
    return bool(abs(g[0] / g[1] - 1.0) > 1e-6)


def _first_upper(pieces):
    """Upper end of the piece containing 0+ (nan if none or if it is 1)."""
    if not pieces or pieces[0][0] > 1e-9 or pieces[0][1] >= 1.0 - 1e-12:
        return math.nan
    return pieces[0][1]


def _target_boundary(pieces, gamma_wide):
    """(kd_star, n_pieces, reason or None) from the linear pieces."""
    if not pieces:
        return math.nan, 0, "no stable k_d in [0, 1)"
    lo, hi = pieces[0]
    if lo > 1e-9:
        return math.nan, len(pieces), (
            "no stable piece contains k_d = 0+ (pieces "
            + ", ".join(f"({a:.6g}, {b:.6g})" for a, b in pieces) + ")")
    if hi >= 1.0 - 1e-12:
        return math.nan, len(pieces), "stable up to k_d = 1: no boundary below 1"
    if len(pieces) > 1:
        nxt = pieces[1][0]
        if _g_from_kd(nxt) <= _g_from_kd(hi) * gamma_wide:
            return math.nan, len(pieces), (
                f"a second stable piece starts at k_d = {nxt:.6g}, inside the "
                f"search bracket of the boundary {hi:.6g}")
    return hi, len(pieces), None


def _canonical_with_arm(human):
    """True for :meth:`HumanModel.canonical` with (or without) an arm."""
    from dataclasses import replace

    return replace(human, arm_mass=0.0, arm_damping=0.0,
                   arm_stiffness=0.0).is_canonical


def _simulate_round(task, user, scalars, arrays, g_grid, e0, n_samples, dt,
                    stats, model="canonical", human=None):
    """One batched simulate call: cases x gains; returns errors, diverged.

    ``model="full"``: twin runs of the full simulator (see the module
    docstring), the errors returned are the twins' difference.
    """
    from models.simulate import simulate

    from models.tasks import LinePath, SinePath

    kd = _kd_from_g(g_grid)
    kw = {k: np.asarray(v, dtype=float)[:, None] for k, v in arrays.items()}
    duration = n_samples * dt
    extra = {}
    full = model == "full"
    if task == "path":
        # a path long enough that no member reaches its end point (a member
        # that reaches it stops, which would flatten its envelope); the
        # tool's x advances no faster than its arc length
        speed = float(np.max(kw["c"] * kw["force"]))
        length = max(1.0, 2.0 * speed * duration + 0.1)
        extra["path"] = SinePath(end=SinePath().start + length) if full \
            else LinePath(length=length)
    if full:
        # twins: on the reference and e0 off it, same seed (the same
        # operator tremor and push), along a last batch axis
        kw = {k: v[..., None] for k, v in kw.items()}
        e_init = e0[:, None, None] * np.array([0.0, 1.0])
        kd_b = kd[..., None]
        if human is not None and user == "human":
            extra["human"] = human
    else:
        e_init = e0[:, None]
        kd_b = kd
        if human is not None and user == "human":
            extra["human"] = human  # the canonical operator with an arm
    r = simulate(task, user, canonical=not full, k_d=kd_b, initial_error=e_init,
                 duration=duration, progress=False, **extra, **kw, **scalars)
    stats["calls"] += 1
    stats["ticks"] += int(r.options["n_ticks"]) * kd_b.size * (2 if full else 1)
    n_rec = r.errors.shape[0]
    errors = r.errors
    if n_rec < n_samples + 1 and bool(np.all(r.diverged)) \
            and not np.any(r.metrics["completed"]):
        # every member diverged, so the run stopped early: the missing
        # samples are nan (classify_growth: diverged, unstable)
        pad = np.full((n_samples + 1 - n_rec,) + errors.shape[1:], np.nan)
        errors = np.concatenate([errors, pad])
    elif n_rec < n_samples + 1 or np.any(r.metrics["completed"]):
        raise RuntimeError(
            f"simulate recorded {n_rec} samples ({n_samples + 1} expected) or a "
            f"member stopped at the end point")
    if full:
        # the path: the difference at the same position along the curve;
        # the cone's error does not depend on the azimuth (a symmetric
        # reference), where the correction would only add the tremor's
        # derivative
        along = r.along if task == "path" else None
        return _twin_difference(errors, along, n_samples + 1), r.diverged.any(axis=-1)
    return errors, r.diverged


def _twin_difference(errors, along, n):
    """The twins' error difference at the same position along the
    reference (first ``n`` records; the twins on the last axis; the plain
    difference when ``along`` is None or too short).

    The twin started off the reference also drifts along it (on a curve the
    normal correction changes the speed of the closest point), and a shift
    ``da`` along a reference whose forced error varies along it adds
    ``da de/da`` to the difference: a neutral mode (the phase of the forced
    periodic motion) that neither grows nor decays and would flatten the
    envelope far below the boundary.  Subtracting it with ``de/da = (de/dk)
    / (da/dk)`` of the reference twin's record leaves the normal dynamics
    (first order in ``da``, which is of the size of ``e0``).  The record
    derivatives ``d/dk`` are central differences of order 6 in the sample
    index (7 points; order 4 and 2 towards the ends): with 3 points the
    neglected term left a periodic residual of about 2e-3 of ``e0`` on the
    sine's crests (c_tau 0.3, 4 N, two frames of latency, k_d 0.066), which
    flattened decaying envelopes there; with 7 points it is about 1e-5.
    """
    e = errors[:n]
    if along is None or e.shape[0] < 3:
        return e[..., 1] - e[..., 0]
    a = np.asarray(along, dtype=float)[:n]
    eA, aA = e[..., 0], a[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        dA = _record_derivative(eA) / _record_derivative(aA)
    dA = np.where(np.isfinite(dA), dA, 0.0)
    return (e[..., 1] - eA) - (a[..., 1] - aA) * dA


def _record_derivative(f):
    """``df/dk`` of a record along axis 0: central differences of order 6
    inside, 4 and 2 towards the ends, one-sided at the two end samples."""
    n = f.shape[0]
    out = np.empty_like(f)
    out[1:-1] = 0.5 * (f[2:] - f[:-2])
    out[0] = f[1] - f[0]
    out[-1] = f[-1] - f[-2]
    if n >= 5:
        out[2:-2] = (8.0 * (f[3:-1] - f[1:-3]) - (f[4:] - f[:-4])) / 12.0
    if n >= 7:
        out[3:-3] = (45.0 * (f[4:-2] - f[2:-4]) - 9.0 * (f[5:-1] - f[1:-5])
                     + (f[6:] - f[:-6])) / 60.0
    return out


def _transition(unstable):
    """Index i of the first unstable point after a stable one per row; -1 if
    the first point is unstable, -2 if none is."""
    out = np.empty(unstable.shape[0], dtype=int)
    for i, row in enumerate(unstable):
        if row[0]:
            out[i] = -1
        elif not row.any():
            out[i] = -2
        else:
            out[i] = int(np.argmax(row))
    return out


#: How a full-simulator case on the sine path is resolved (module notes).
FLOQUET_CRITERION = (
    "resolved by the Floquet analysis (analysis.orbit_floquet) when the largest Floquet "
    "exponent of the simulator's periodic orbit is < 0 at the simulator's stable bracket "
    "end and > 0 at its unstable end (the simulated growth and the predicted "
    "multipliers agree in sign at both ends)")


def _floquet_resolve(user, design, g_lo, g_hi, settle_s=0.0, horizon_s=1.0, human=None):
    """Floquet reference of one sine-path case: ``(kd_floquet, (exp_lo,
    exp_hi), resolved, note)``; the exponents ``ln rho / period`` (1/s) at
    the simulator's bracket ends ``g_lo`` (stable there) and ``g_hi``.

    The reference is the Floquet analysis of the simulator's own periodic
    orbit (:func:`analysis.orbit_floquet.sine_orbit_check`); for the
    operator, at constant push with the push variation's frozen shift over
    the measured window ``[settle_s, horizon_s]``
    (:func:`analysis.full_model.frozen_push_shift`), tremor left out."""
    from analysis.orbit_floquet import sine_orbit_check

    shift = 0.0
    if user == "human":
        from models.users import HumanModel

        from .full_model import frozen_push_shift

        human = HumanModel() if human is None else human
        if human.sees != "display" or human.has_arm or human.force_noise:
            return math.nan, (math.nan, math.nan), True, (
                "no Floquet reference (the orbit model has the display operator "
                "without arm or force noise)")
        shift = frozen_push_shift("path", human, settle_s=settle_s, horizon_s=horizon_s,
                                  force=design["force"])
    kw = {k: v for k, v in design.items() if k in _CASE_KEYWORDS}
    if user == "perfect":
        kw = {k: v for k, v in kw.items() if k not in ("human_gain", "human_delay")}
    try:
        kf, ex, _b = sine_orbit_check(user, (g_lo, g_hi), push_shift=shift, **kw)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return math.nan, (math.nan, math.nan), False, f"unresolved: no Floquet orbit ({exc})"
    ex = (float(ex[0]), float(ex[1]))
    if _b.kind != "crossing":
        # the stable window ends with the orbit itself: no crossing to compare
        # the twins' bracket with (the simulator's own verdict on periodicity
        # is scripts/sine_periodicity.py)
        return kf, ex, False, f"unresolved by the twins: Floquet reading: {_b.bifurcation}"
    if ex[0] < 0.0 < ex[1]:
        return kf, ex, True, ("resolved by the Floquet multipliers at both bracket ends "
                              f"({_b.bifurcation})")
    if not (math.isfinite(ex[0]) and math.isfinite(ex[1])):
        return kf, ex, False, (
            "unresolved: no Floquet exponent at a bracket end (the orbit's Newton "
            f"iteration stalled there; exponents {ex[0]:+.3g}, {ex[1]:+.3g} /s)")
    return kf, ex, False, (
        f"unresolved: the Floquet exponents at the bracket ends ({ex[0]:+.3g}, "
        f"{ex[1]:+.3g} /s) do not match the simulator (stable, unstable)")


def _floquet_resolve_args(args):
    return _floquet_resolve(*args)


def _floquet_many(jobs, workers):
    """:func:`_floquet_resolve` over ``jobs`` (argument tuples), in a process
    pool of ``workers`` when there are several."""
    if workers <= 1 or len(jobs) < 2:
        return [_floquet_resolve(*a) for a in jobs]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(_floquet_resolve_args, jobs))


def validate_boundaries(cases=None, *, resolution=0.002, kappa=1.0, points=12,
                        gamma=1.3, floor=1e-4, ceiling=1e2, max_samples=40000,
                        progress=None, model="canonical", human=None,
                        floquet=True, floquet_workers=None):
    """Simulated against exact linear ``k_d`` boundaries, batched.

    Parameters
    ----------
    cases : sequence of ValidationCase, optional
        Default :func:`validation_cases` ``("full")``.
    resolution : float
        Relative loop-gain offset the horizon must resolve, in
        [:data:`MIN_RESOLUTION`, 0.1] (default 0.002, a tenth of the 2 %
        target).
    kappa : float
        Envelope change (natural log) at that offset over the measured part,
        in (0, 10].
    points : int
        Gains per case and round, in [4, 64].
    gamma : float
        Search bracket ``[g*/gamma, g* gamma]`` of round 0, in (1, 4].
    floor, ceiling : float
        Envelope range of :func:`classify_growth`.
    max_samples : int
        Upper limit of the horizon in samples, in [100,
        :data:`MAX_SAMPLES`].
    progress : callable, optional
        Called with a one-line message after each simulate call.
    model : {"canonical", "full"}
        The simulator validated: its canonical configuration (the linear
        model's assumptions: straight path, exact-rotation cone, canonical
        operator), or the full default models (sine path, joint-space Euler
        on the cone, the operator with tremor and push variation) through
        twin runs (module docstring).
    human : models.users.HumanModel, optional
        ``model="full"``: the operator's extras (default
        :class:`~models.users.HumanModel`, the documented operator).  With
        an arm impedance, the linear boundary includes it too (the
        ``arm_*`` keywords of :func:`symbolic.plant_arrays`).
        ``model="canonical"`` takes the canonical operator with an arm
        (``HumanModel.canonical().with_arm()``) and nothing else.
        Cases may carry the controller keywords
        (:data:`models.params.CONTROLLER_KEYWORDS`), passed to the linear
        model and the simulator alike.
    floquet : bool
        ``model="full"``: compute the sine-path cases' Floquet references
        (default True).  With False they are skipped: ``floquet_boundary``
        and ``rate_floquet`` are nan, and such a case is ``resolved`` by the
        growth-rate check of the cone's cases (its note says when not).
    floquet_workers : int, optional
        ``model="full"``: processes for the sine path's Floquet references
        (:func:`analysis.orbit_floquet.sine_orbit_check`, a few seconds a
        case); default ``min(2, os.cpu_count())``.

    Returns
    -------
    ValidationResult

    Raises
    ------
    ValueError
        For arguments out of range (named).

    Examples
    --------
    >>> res = validate_boundaries([ValidationCase.make("path", "perfect")],
    ...                           resolution=0.01, points=6)
    >>> c = res.cases[0]
    >>> round(c.linear_boundary, 4), c.rel_disagreement < 0.001
    (0.1917, True)
    """
    t_start = _time.perf_counter()
    from models._checks import check_callback, check_int, check_range

    if cases is None:
        cases = validation_cases("full")
    elif isinstance(cases, (str, bytes, ValidationCase)) or not hasattr(cases, "__iter__"):
        raise ValueError(f"cases={cases!r} must be a sequence of ValidationCase "
                         f"(or None: validation_cases('full'))")
    cases = tuple(cases)
    for name, v, lo, hi, lo_open in (("resolution", resolution, MIN_RESOLUTION, 0.1, False),
                                     ("kappa", kappa, 0.0, 10.0, True),
                                     ("gamma", gamma, 1.0, 4.0, True)):
        check_range(v, name, lo, hi, lo_open=lo_open, hi_open=False)
        if np.ndim(v):
            raise ValueError(f"{name} must be a scalar (got shape {np.shape(v)})")
    points = check_int(points, "points", 4, 64)
    max_samples = check_int(max_samples, "max_samples", 100, MAX_SAMPLES)
    check_callback(progress, "progress", flag=False)
    if floquet_workers is not None:
        floquet_workers = check_int(floquet_workers, "floquet_workers", 1, 64)
    if not isinstance(floquet, bool):
        raise ValueError(f"floquet={floquet!r} must be True or False")
    if model not in ("canonical", "full"):
        raise ValueError(f"model={model!r} is not one of ('canonical', 'full')")
    if human is not None:
        from models.users import HumanModel

        if not isinstance(human, HumanModel):
            raise ValueError(f"human={human!r} is not a HumanModel")
        if model != "full" and not _canonical_with_arm(human):
            raise ValueError("human= is only used with model='full', or with "
                             "model='canonical' as the canonical operator with "
                             "an arm (HumanModel.canonical().with_arm(...))")
    for c in cases:
        if not isinstance(c, ValidationCase):
            raise ValueError(f"cases contains {c!r}, not a ValidationCase")
    gamma_wide = gamma * gamma
    stats = {"calls": 0, "ticks": 0}
    model_rotates = linear_model_rotates() if any(c.task == "rcm" for c in cases) else False
    done, excluded = [], []
    # group by task, user and simulator structure (scalar keywords)
    groups = {}
    for i, c in enumerate(cases):
        groups.setdefault((c.task, c.user, c.structure()), []).append(i)
    results = [None] * len(cases)
    for (task, user, struct), idx in groups.items():
        scalars = dict(struct)
        # the linear model's keywords: the simulator's, and the operator's
        # arm impedance when the full simulator's operator has one
        lin_sc = dict(scalars)
        if user == "human" and human is not None and human.has_arm:
            lin_sc.update(arm_mass=human.arm_mass, arm_damping=human.arm_damping,
                          arm_stiffness=human.arm_stiffness, lever_arm=human.lever_arm)
        designs = [cases[i].design() for i in idx]
        arrays = {k: np.array([d[k] for d in designs]) for k in _BATCH_KEYWORDS}
        lin = stable_kd_intervals_batch(task, user, **lin_sc, **arrays)
        keep, kd_star, npieces = [], [], []
        for j, i in enumerate(idx):
            pieces = tuple(lin.intervals[j])
            kds, npc, reason = _target_boundary(pieces, gamma_wide)
            if reason is not None:
                results[i] = ExcludedCase(cases[i], reason, pieces)
                continue
            keep.append(j)
            kd_star.append(kds)
            npieces.append(npc)
        if not keep:
            continue
        keep = np.array(keep)
        kd_star = np.array(kd_star)
        arr = {k: v[keep] for k, v in arrays.items()}
        plan = _plan(task, user, lin_sc, arr, kd_star, resolution=resolution,
                     kappa=kappa, max_samples=max_samples)
        if model == "full" and task == "path":
            plan = _curvature_windows(plan, arr, max_samples)
        dt = plan["dt"]
        W = plan["window"]
        n_samples = int(np.max(plan["settle"] + plan["meas"]))
        settle = n_samples - plan["meas"]      # each case measures its own n_meas
        g_star = _g_from_kd(kd_star)
        s_err = float(scalars["error_scale"])
        e0 = _E0_GSE / (g_star * gamma_wide * s_err)

        def run(g_grid, rows, _arr=arr, _e0=e0, _settle=settle, _W=W):
            err, div = _simulate_round(task, user, scalars,
                                       {k: v[rows] for k, v in _arr.items()},
                                       g_grid, _e0[rows], n_samples, dt, stats,
                                       model, human)
            rate = np.full(g_grid.shape, np.nan)
            uns = np.zeros(g_grid.shape, bool)
            for r_i, row in enumerate(rows):
                ge = classify_growth(err[:n_samples + 1, r_i], initial_error=_e0[row],
                                     settle=int(_settle[row]), window=int(_W[row]),
                                     floor=floor, ceiling=ceiling, diverged=div[r_i])
                rate[r_i], uns[r_i] = ge.rate, ge.unstable
            if progress is not None:
                progress(f"{task}/{user} {len(rows)} cases x {g_grid.shape[1]} gains, "
                         f"{n_samples} samples of {dt:.4g} s")
            return rate, uns

        # round 0 (and one wider retry where the bracket ends are wrong)
        rows = np.arange(keep.size)
        u = np.linspace(-1.0, 1.0, points)
        g0 = g_star[:, None] * gamma ** u[None, :]
        rate0, uns0 = run(g0, rows)
        tr = _transition(uns0)
        retry = np.nonzero(tr < 0)[0]
        if retry.size:
            gw = g_star[retry, None] * gamma_wide ** u[None, :]
            rw, uw = run(gw, retry)
            g0[retry], rate0[retry], uns0[retry] = gw, rw, uw
            tr = _transition(uns0)
        # round 1 across the bracket
        ok = np.nonzero(tr > 0)[0]
        lo_g = np.full(keep.size, np.nan)
        hi_g = np.full(keep.size, np.nan)
        est = np.full(keep.size, "failed", dtype=object)
        r_lo = np.full(keep.size, np.nan)
        r_hi = np.full(keep.size, np.nan)
        g_sim = np.full(keep.size, np.nan)
        if ok.size:
            a = g0[ok, tr[ok] - 1]
            b = g0[ok, tr[ok]]
            v = np.linspace(0.0, 1.0, points)
            g1 = np.exp(np.log(a)[:, None] + v[None, :] * np.log(b / a)[:, None])
            rate1, uns1 = run(g1, ok)
            tr1 = _transition(uns1)
            for m, row in enumerate(ok):
                t1 = tr1[m]
                if t1 <= 0:
                    # round 1 contradicts round 0 at the ends: keep round 0
                    ga, gb, ra, rb = a[m], b[m], rate0[row, tr[row] - 1], rate0[row, tr[row]]
                else:
                    ga, gb, ra, rb = g1[m, t1 - 1], g1[m, t1], rate1[m, t1 - 1], rate1[m, t1]
                lo_g[row], hi_g[row], r_lo[row], r_hi[row] = ga, gb, ra, rb
                if np.isfinite(ra) and np.isfinite(rb) and ra <= 0 < rb:
                    lg = math.log(ga) + (0 - ra) / (rb - ra) * math.log(gb / ga)
                    g_sim[row] = math.exp(lg)
                    est[row] = "interpolated"
                else:
                    g_sim[row] = math.sqrt(ga * gb)
                    est[row] = "midpoint"
        # diagnosis: the linear boundary with a, h scaled by cos(Delta)
        delta = np.array([rotation_angle(task, designs[j]) for j in keep])
        kd_rot = np.full(keep.size, np.nan)
        if task == "rcm" and not model_rotates:
            cosd = np.cos(delta)
            rot = stable_kd_intervals_batch(
                task, user, **{k: v for k, v in lin_sc.items() if k != "error_scale"},
                **{k: v for k, v in arr.items() if k != "human_gain"},
                error_scale=scalars["error_scale"] * cosd,
                human_gain=arr["human_gain"] * cosd)
            kd_rot = np.array([_first_upper(tuple(p)) for p in rot.intervals])
        elif task == "path" and not model_rotates:
            kd_rot = kd_star.copy()  # a straight path does not turn
        # linear rates at the bracket ends (independent check of the rate)
        rl_lo = np.full(keep.size, np.nan)
        rl_hi = np.full(keep.size, np.nan)
        if ok.size:
            arr_ok = {k: v[ok] for k, v in arr.items()}
            rl_lo[ok] = np.log(_spectral_radius(
                _plant_A(task, user, lin_sc, arr_ok, _kd_from_g(lo_g[ok])).A)) / dt
            rl_hi[ok] = np.log(_spectral_radius(
                _plant_A(task, user, lin_sc, arr_ok, _kd_from_g(hi_g[ok])).A)) / dt
        # the Floquet references of the sine-path cases (the simulator's own
        # periodic orbit; no arm impedance in that model), in parallel
        arm = "arm_mass" in lin_sc
        floq = {}
        if model == "full" and task == "path" and not arm and floquet:
            rows_f = [m for m in range(keep.size) if est[m] != "failed"]
            jobs = [(user, designs[keep[m]], float(lo_g[m]), float(hi_g[m]),
                     float(n_samples - plan["meas"][m]) * dt, n_samples * dt, human)
                    for m in rows_f]
            workers = floquet_workers if floquet_workers is not None else min(
                2, os.cpu_count() or 1)
            floq = dict(zip(rows_f, _floquet_many(jobs, workers)))
        for m, j in enumerate(keep):
            i = idx[j]
            kl = float(kd_star[m])
            gs = float(g_sim[m])
            ks = float(_kd_from_g(gs)) if math.isfinite(gs) else math.nan
            failed = est[m] == "failed"
            note, side, resolved = "", "", True
            if failed:
                side = "stable" if tr[m] == -2 else "unstable"
                note = ("no simulated transition between k_d = "
                        f"{float(_kd_from_g(g_star[m] / gamma_wide)):.6g} and "
                        f"{float(_kd_from_g(g_star[m] * gamma_wide)):.6g} ("
                        + ("stable at every gain)" if side == "stable" else
                           "unstable at the lowest gain)"))
            elif npieces[m] > 1:
                note = f"{npieces[m]} stable pieces; the first one's upper end"
            kf, rf = math.nan, (math.nan, math.nan)
            if m in floq:
                kf, rf, resolved, fnote = floq[m]
                note = ((note + "; ") if note else "") + fnote
            elif not failed and model == "full":
                rs = np.abs(np.array([r_lo[m], r_hi[m]], dtype=float)) / dt
                rl = np.abs(np.array([rl_lo[m], rl_hi[m]], dtype=float))
                if np.all(np.isfinite(rl)) and not np.any(rs >= _FLAT * np.min(rl)):
                    resolved = False
                    note = ((note + "; ") if note else "") + _UNRESOLVED
            n_meas = int(plan["meas"][m])
            results[i] = CaseValidation(
                case=cases[i], linear_boundary=kl, simulated_boundary=ks,
                bracket=(float(_kd_from_g(lo_g[m])) if not failed else math.nan,
                         float(_kd_from_g(hi_g[m])) if not failed else math.nan),
                rel_disagreement=math.inf if failed else abs(ks - kl) / kl,
                rel_disagreement_g=math.inf if failed else
                abs(gs - float(g_star[m])) / float(g_star[m]),
                estimate=str(est[m]), horizon_s=n_samples * dt,
                settle_s=float(settle[m]) * dt, dt=dt, window=int(W[m]),
                initial_error=float(e0[m]), sigma=float(plan["sigma"][m]),
                rho2=float(plan["rho2"][m]), crossing_angle=float(plan["theta"][m]),
                resolution_g=kappa / (float(plan["sigma"][m]) * n_meas),
                rate_sim=(float(r_lo[m]) / dt, float(r_hi[m]) / dt),
                rate_lin=(float(rl_lo[m]), float(rl_hi[m])),
                n_pieces=int(npieces[m]), rotation_angle=float(delta[m]),
                linear_boundary_rotated=float(kd_rot[m]),
                rel_disagreement_rotated=math.inf if failed else
                abs(ks - float(kd_rot[m])) / float(kd_rot[m]),  # nan if skipped
                note=note, resolved=resolved, no_transition=side,
                floquet_boundary=kf,
                rel_disagreement_floquet=abs(ks - kf) / kf if math.isfinite(kf)
                and not failed else math.nan,
                rate_floquet=rf)
    for r in results:
        (done if isinstance(r, CaseValidation) else excluded).append(r)
    mx = max((c.rel_disagreement for c in done), default=math.nan)
    mxg = max((c.rel_disagreement_g for c in done), default=math.nan)
    mxr = max((c.rel_disagreement_rotated for c in done
               if not math.isnan(c.rel_disagreement_rotated)), default=math.nan)
    return ValidationResult(
        cases=tuple(done), excluded=tuple(excluded), max_rel_disagreement=mx,
        max_rel_disagreement_g=mxg, max_rel_disagreement_rotated=mxr,
        linear_model_rotates=model_rotates,
        max_horizon_s=max((c.horizon_s for c in done), default=0.0),
        method=(f"batched grid bisection in ln g: {points} gains in "
                f"[g*/{gamma:g}, {gamma:g} g*] (retry x{gamma:g}^2), {points} gains "
                f"across the bracket, zero of the growth rate interpolated"),
        criterion=(("twin runs of the full simulator (on the reference and e0 "
                    "off it, same seed), e = their error difference; "
                    if model == "full" else "")
                   + "least-squares slope of ln RMS(e/e0) over windows of >= 4 "
                   f"periods after settling; unstable if diverged, |e| > {ceiling:g} e0 "
                   f"or slope > 0; stable if RMS < {floor:g} e0 or slope <= 0"),
        model=model,
        settings=dict(resolution=resolution, kappa=kappa, points=points, gamma=gamma,
                      floor=floor, ceiling=ceiling, settle_decay=_SETTLE_DECAY,
                      e0_gse=_E0_GSE, max_samples=max_samples),
        n_simulate_calls=stats["calls"], n_member_ticks=stats["ticks"],
        elapsed_s=_time.perf_counter() - t_start)


# --------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------
#: Columns of ``paper_figs/validation.csv``.
_CSV_COLUMNS = (
    ("task", "user", "label", "status") + _CASE_KEYWORDS
    + ("kd_linear", "kd_simulated", "rel_disagreement", "rel_disagreement_g",
       "kd_bracket_lo", "kd_bracket_hi", "estimate", "horizon_s", "settle_s",
       "dt_s", "window_samples", "initial_error", "sigma_per_sample", "rho2",
       "crossing_angle_rad", "resolution_g", "rate_sim_lo_per_s",
       "rate_sim_hi_per_s", "rate_lin_lo_per_s", "rate_lin_hi_per_s",
       "n_pieces", "rotation_angle_rad", "kd_linear_rotated",
       "rel_disagreement_rotated", "kd_floquet", "rel_disagreement_floquet",
       "rate_floquet_lo_per_s", "rate_floquet_hi_per_s", "note")
)


def _num(x):
    return "" if x is None or (isinstance(x, float) and not math.isfinite(x)) else repr(float(x))


def validation_csv_text(result):
    """The CSV text of a :class:`ValidationResult` (one row per case).

    Validated cases have ``status = validated``; excluded ones
    ``status = excluded`` and the reason in ``note``.  Undefined numbers are
    empty fields.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_CSV_COLUMNS)
    for c in result.cases:
        d = c.case.design()
        w.writerow([c.case.task, c.case.user, c.case.label, "validated"]
                   + [_num(d[k]) for k in _CASE_KEYWORDS]
                   + [_num(c.linear_boundary), _num(c.simulated_boundary),
                      _num(c.rel_disagreement), _num(c.rel_disagreement_g),
                      _num(c.bracket[0]), _num(c.bracket[1]), c.estimate,
                      _num(c.horizon_s), _num(c.settle_s), _num(c.dt), c.window,
                      _num(c.initial_error), _num(c.sigma), _num(c.rho2),
                      _num(c.crossing_angle), _num(c.resolution_g),
                      _num(c.rate_sim[0]), _num(c.rate_sim[1]),
                      _num(c.rate_lin[0]), _num(c.rate_lin[1]), c.n_pieces,
                      _num(c.rotation_angle), _num(c.linear_boundary_rotated),
                      _num(c.rel_disagreement_rotated), _num(c.floquet_boundary),
                      _num(c.rel_disagreement_floquet), _num(c.rate_floquet[0]),
                      _num(c.rate_floquet[1]), c.note])
    for x in result.excluded:
        d = x.case.design()
        w.writerow([x.case.task, x.case.user, x.case.label, "excluded"]
                   + [_num(d[k]) for k in _CASE_KEYWORDS]
                   + [""] * (len(_CSV_COLUMNS) - 4 - len(_CASE_KEYWORDS) - 9)
                   + [len(x.intervals), "", "", "", "", "", "", "", x.reason])
    return buf.getvalue()


def write_validation_csv(result, path):
    """Write :func:`validation_csv_text` to ``path`` atomically.

    A temporary file in the same folder, then :func:`os.replace`.  Returns
    the path.
    """
    from .io import atomic_write_text

    return atomic_write_text(path, validation_csv_text(result))


_STYLE = {("path", "perfect"): ("o", "C0"), ("path", "human"): ("s", "C1"),
          ("rcm", "perfect"): ("^", "C2"), ("rcm", "human"): ("D", "C3")}


def _shown_disagreement(c):
    """The disagreement to plot: a bracket-midpoint estimate is only known to
    half its bracket (it can coincide with the linear value)."""
    rel = c.rel_disagreement
    if c.estimate == "midpoint" and all(math.isfinite(b) for b in c.bracket):
        rel = max(rel, 0.5 * (c.bracket[1] - c.bracket[0]) / c.linear_boundary)
    return rel


def plot_validation(result, axes=None):
    """Simulated against linear boundaries, identity line and the 2 % band.

    Parameters
    ----------
    result : ValidationResult
    axes : sequence of three matplotlib Axes, optional
        (1) ``k_d`` simulated against linear, with the identity line and the
        +/- 2 % band; (2) canonical simulator: the relative disagreement per
        case against the linear boundary (log scale), the 2 % target dashed;
        full simulator: the signed shift ``ln(g_sim / g*)`` (symmetric log
        scale; positive: the simulator is more stable, the linear bound
        conservative), the +/- 2 % lines dashed; (3) cone cases: the
        residual in ``g`` against the linear model (which has the rotating
        error frame when :func:`linear_model_rotates`) against the rotation
        angle ``Delta`` of the error frame, with ``1/cos(Delta) - 1``, the
        shift a one-dimensional (non-rotating) model would miss.  Created
        (one figure) when omitted.

    Returns
    -------
    list of matplotlib artists
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(1, 3, figsize=(16, 4.8))
    ax, bx, cx = axes
    arts = []
    signed = result.model == "full"
    x = np.linspace(0.0, 1.0, 201)
    arts.append(ax.fill_between(x, x * (1 - VALIDATION_TARGET), x * (1 + VALIDATION_TARGET),
                                color="0.85", label=r"$\pm$2 % band"))
    arts += ax.plot(x, x, "k-", lw=0.7, label="identity")
    for (task, user), (mk, col) in _STYLE.items():
        every = [c for c in result.cases if (c.case.task, c.case.user) == (task, user)]
        if not every:
            continue
        # unresolved cases (full simulator, flat envelope): hollow markers,
        # and left out of the rotating-frame panel
        unres = [c for c in every if not c.resolved]
        sel = [c for c in every if c.resolved]
        kl = np.array([c.linear_boundary for c in sel])
        ks = np.array([c.simulated_boundary for c in sel])
        rel = np.array([_shown_disagreement(c) for c in sel])
        arts.append(ax.scatter(kl, ks, marker=mk, s=16, color=col, label=f"{task}/{user}"))
        if signed:
            yb, hb = _signed_shift(sel)
            if np.any(hb > 0):
                arts.append(bx.errorbar(kl[hb > 0], yb[hb > 0], yerr=hb[hb > 0], fmt="none",
                                        ecolor=col, elinewidth=0.5, alpha=0.35))
        else:
            yb = np.maximum(rel, 1e-12)
        arts.append(bx.scatter(kl, yb, marker=mk, s=16, color=col, label=f"{task}/{user}"))
        if unres:
            ku = np.array([c.linear_boundary for c in unres])
            arts.append(ax.scatter(ku, [c.simulated_boundary for c in unres], marker=mk,
                                   s=16, facecolors="none", edgecolors=col,
                                   label=f"{task}/{user} unresolved"))
            yu = (_signed_shift(unres)[0] if signed else
                  np.maximum([_shown_disagreement(c) for c in unres], 1e-12))
            arts.append(bx.scatter(ku, yu, marker=mk, s=16,
                                   facecolors="none", edgecolors=col))
        if task == "rcm":
            dl = np.array([c.rotation_angle for c in sel])
            rg = np.array([c.rel_disagreement_g for c in sel])
            rr = np.array([c.rel_disagreement_rotated for c in sel])
            arts.append(cx.scatter(dl, np.maximum(rg, 1e-12), marker=mk, s=20, color=col,
                                   label=f"{user}: vs linear (g)"))
            if np.any(np.isfinite(rr)):
                arts.append(cx.scatter(dl, np.maximum(rr, 1e-12), marker=mk, s=20,
                                       facecolors="none", edgecolors=col,
                                       label=f"{user}: vs cos-scaled linear (k_d)"))
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xlabel(r"linear boundary $k_d^*$ (exact)")
    ax.set_ylabel(r"simulated boundary $k_d$")
    fin = [c for c in result.cases if math.isfinite(c.rel_disagreement) and c.resolved]
    n_unres = sum(not c.resolved for c in result.cases)
    n_none = sum(not math.isfinite(c.rel_disagreement) for c in result.cases)
    worst = max(fin, key=lambda c: c.rel_disagreement, default=None)
    where = ""
    if worst is not None and signed:
        side = ("simulator more stable" if worst.simulated_boundary > worst.linear_boundary
                else "simulator less stable")
        where = f" ({worst.case.task}/{worst.case.user}, {side})"
    ax.set_title(f"{result.model} simulator: {len(result.cases)} cases"
                 + (f", {n_none} without a transition" if n_none else "")
                 + (f", {n_unres} unresolved (hollow)" if n_unres else "")
                 + "\nmax rel. disagreement (resolved) "
                 + (f"{worst.rel_disagreement:.2e}" if worst is not None else "nan")
                 + ("\n" if where else "") + where.strip(" ()"),
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    bx.set_xlim(0, 1)
    bx.set_xlabel(r"linear boundary $k_d^*$")
    if signed:
        for sgn in (1, -1):
            arts += bx.plot([0, 1], [sgn * VALIDATION_TARGET] * 2, "k--", lw=0.8)
            arts.append(bx.text(0.52, sgn * VALIDATION_TARGET * 1.15, f"{sgn * 2:+d} % (the "
                                "canonical validation's target)", fontsize=7,
                                va="bottom" if sgn > 0 else "top"))
        arts += bx.plot([0, 1], [0, 0], "k-", lw=0.5)
        bx.set_yscale("symlog", linthresh=1e-3)
        bx.set_ylabel(r"$\ln(g_{sim} / g^*)$  (> 0: linear bound conservative)")
        bx.set_title("signed shift per case (markers as on the left;\nbars: the half "
                     "bracket of a bracket-midpoint estimate)", fontsize=9)
    else:
        arts += bx.plot([0, 1], [VALIDATION_TARGET] * 2, "k--", lw=0.8, label="2 % target")
        bx.set_yscale("log")
        bx.set_ylabel(r"$|k_{sim} - k_{lin}| / k_{lin}$")
        bx.set_title("relative disagreement per case (bracket-midpoint estimates: "
                     "their half bracket)", fontsize=9)
        bx.legend(fontsize=8, loc="lower left")
    d = np.geomspace(1e-3, 0.5, 100)
    arts += cx.plot(d, 1.0 / np.cos(d) - 1.0, "k-", lw=0.8,
                    label=r"$1/\cos\Delta - 1$: the shift a non-rotating model misses")
    arts += cx.plot(d, np.full_like(d, VALIDATION_TARGET), "k--", lw=0.8, label="2 % target")
    cx.set_xscale("log")
    cx.set_yscale("log")
    cx.set_xlabel(r"cone: error-frame turn $\Delta = cFT(d + LN + N/2)$ (rad)")
    cx.set_ylabel(r"$|g_{sim} - g^*| / g^*$")
    cx.set_title("cone: residual against the linear model" + (
        "\n(which has the rotating error frame)" if result.linear_model_rotates
        else "\n(without the rotating error frame)"), fontsize=10)
    cx.legend(fontsize=7, loc="lower right")
    return arts


def _signed_shift(cases):
    """``ln(g_sim / g*)`` per case and the half bracket of a bracket-midpoint
    estimate (0 for an interpolated one)."""
    v, hb = [], []
    for c in cases:
        v.append(math.log(float(_g_from_kd(c.simulated_boundary))
                          / float(_g_from_kd(c.linear_boundary))))
        h = 0.0
        if c.estimate == "midpoint" and all(math.isfinite(b) for b in c.bracket):
            h = 0.5 * math.log(float(_g_from_kd(c.bracket[1]))
                               / float(_g_from_kd(c.bracket[0])))
        hb.append(h)
    return np.array(v), np.array(hb)


# --------------------------------------------------------------------------
# the paper's observations (section IV.B), explained by the analysis
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class FactorStep:
    """The linear boundary with some keywords replaced.

    Attributes
    ----------
    name : str
        What was replaced (``"error_scale"``, ``"timing"``, ...).
    replaced : dict
        The keywords and values put in (``user`` included when it changes).
    kd_star, g_star : float
        Upper end of the stable piece containing 0+ and its
        ``g = k_d / (1 - k_d)`` (nan if none below 1).
    log_ratio : float
        ``ln(g* / g*_base)``: the step's share of the total
        ``ln(g*_target / g*_base)``.
    a_star : float
        Critical fixture loop gain ``c (1 - c_tau) F s g*`` (1/s).
    """

    name: str
    replaced: dict
    kd_star: float
    g_star: float
    log_ratio: float
    a_star: float


@dataclass(frozen=True)
class KdGapExplanation:
    """Why one task/user tolerates a much larger ``k_d`` than another.

    The loop gain is ``a = c (1 - c_tau) F s g`` (eq. 11 linearised,
    ``g = k_d / (1 - k_d)``): the stable limit ``g*`` is the critical
    loop gain ``a*`` (set by the timing: sample rate and delays, and the
    operator's loop) divided by the product ``c (1 - c_tau) F s``.

    Attributes
    ----------
    base, target : (str, str)
        ``(task, user)`` of the two designs (default the cooperative path
        and the autonomous cone).
    base_design, target_design : dict
        Their keywords (``k_d`` excluded).
    base_step, target_step : FactorStep
        The two boundaries.
    one_at_a_time : tuple of FactorStep
        Each keyword (and the user) of ``base`` replaced by ``target``'s,
        one at a time, the others kept.
    grouped : tuple of FactorStep
        Dimensionally consistent groups, one at a time: ``"timing"`` (servo
        period and delay, sensor period and latency), ``"speed c F s"``
        (the reference speed in error units per second), ``"1 - c_tau"``,
        ``"user"``.
    chain : tuple of FactorStep
        The groups applied cumulatively; the last equals ``target_step``.
    chain_residual : float
        ``|k*_chain_end - k*_target|`` (0 up to the 1e-9 tolerance: the two
        tasks share the canonical linear model).
    tau : (float, float)
        :func:`loop_delay` of base and target (s).
    a_star_approx : (float, float)
        ``pi / (2 tau)`` (1/s), the continuous-time estimate of ``a*``
        (perfect user).
    speed : (float, float)
        ``c F s`` of base and target (error units per second).
    """

    base: tuple
    target: tuple
    base_design: dict
    target_design: dict
    base_step: FactorStep
    target_step: FactorStep
    one_at_a_time: tuple
    grouped: tuple
    chain: tuple
    chain_residual: float
    tau: tuple
    a_star_approx: tuple
    speed: tuple

    @property
    def total_log_ratio(self):
        """``ln(g*_target / g*_base)``."""
        return self.target_step.log_ratio


_TIMING = ("servo_period", "servo_delay", "sensor_period", "sensor_latency")
_HUMAN = ("human_gain", "human_delay")


def _kd_star(task, user, design):
    import warnings

    from .stability import StabilityWarning, stable_kd_intervals

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        pieces = stable_kd_intervals(task, user, **design).intervals
    return _first_upper(tuple(pieces))


def _step(name, replaced, task, user, design, g_base):
    kd = _kd_star(task, user, design)
    g = float(_g_from_kd(kd)) if math.isfinite(kd) else math.nan
    per_g = design["c"] * (1.0 - design["c_tau"]) * design["force"] * design["error_scale"]
    return FactorStep(name=name, replaced=dict(replaced), kd_star=kd, g_star=g,
                      log_ratio=math.log(g / g_base) if g_base else 0.0,
                      a_star=per_g * g)


def _with(task, user, design, repl):
    """``(task, user, design)`` with ``repl`` put in.

    Switching to the perfect user drops the operator's keywords.  While the
    operator stays, replacing ``c`` keeps the operator's own loop gain
    ``h = c c_tau K_h`` (``K_h`` rescaled, recorded): ``c`` is then a factor
    of the fixture loop only (``c_tau`` is not rescaled: ``c_tau = 0``
    blocks the operator's corrective force, which is physics).
    """
    d = dict(design)
    repl = dict(repl)
    user2 = repl.get("user", user)
    if user2 == "human" and "c" in repl and "human_gain" not in repl:
        repl["human_gain"] = d["human_gain"] * d["c"] / repl["c"]
    d.update({k: v for k, v in repl.items() if k != "user"})
    if user2 == "perfect":
        d["human_gain"], d["human_delay"] = 0.0, 0.0
    return task, user2, d, repl


def _step_with(name, task, user, design, repl, g_base):
    t, u, d, r = _with(task, user, design, repl)
    return _step(name, r, t, u, d, g_base)


def explain_kd_gap(base=("path", "human"), target=("rcm", "perfect")):
    """Attribute the gap between two stable ``k_d`` limits to its factors.

    Every keyword of ``base`` that differs from ``target`` is replaced by
    the target's value, one at a time (the others kept at the base's), and
    the exact linear boundary recomputed (:func:`stable_kd_intervals`);
    then the same for the dimensionally consistent groups, and cumulatively
    (user first).  For the perfect user ``g* = a*(timing) / (c (1 - c_tau)
    F s)`` exactly, so the log ratios of the gain factors add; the timing
    keywords and the operator change the critical loop gain ``a*``.  While
    the operator stays in the loop, replacing ``c`` keeps the operator's
    loop gain ``h = c c_tau K_h`` (``K_h`` rescaled and recorded).

    Parameters
    ----------
    base, target : (str, str)
        ``(task, user)``; the designs are :func:`models.params.paper_design`.
        The target's user must be ``"perfect"`` or equal to the base's.

    Returns
    -------
    KdGapExplanation

    Raises
    ------
    ValueError
        For a human target with a perfect base.

    Examples
    --------
    >>> x = explain_kd_gap(("path", "perfect"), ("rcm", "perfect"))
    >>> round(x.base_step.kd_star, 4), round(x.target_step.kd_star, 4)
    (0.1917, 0.9967)
    >>> [(s.name, round(s.log_ratio, 2)) for s in x.grouped]
    [('timing', 2.31), ('speed c F s', 5.19), ('1 - c_tau', -0.36)]
    """
    (bt, bu), (tt, tu) = base, target
    if tu == "human" and bu != "human":
        raise ValueError(f"target={target!r}: a human target needs a human base")
    bd = paper_design(bt, bu)
    td = paper_design(tt, tu)
    bd.pop("k_d")
    td.pop("k_d")
    b0 = _step("base", {}, bt, bu, bd, 0.0)
    g0 = b0.g_star
    tstep = _step("target", {}, tt, tu, td, g0)
    task = bt  # the canonical linear model is the same for both tasks
    one = []
    if bu != tu:
        one.append(_step_with("user", task, bu, bd, {"user": tu}, g0))
    for k in _CASE_KEYWORDS:
        if bd[k] == td[k]:
            continue
        repl = {k: td[k]}
        if k == "sensor_period":
            # keep the latency in seconds (a whole number of the new frames)
            lat = bd["sensor_latency"] / td[k]
            if abs(lat - round(lat)) > 1e-9 * max(1.0, lat):
                raise ValueError(f"sensor_latency={bd['sensor_latency']:g} s is not a "
                                 f"whole number of frames of {td[k]:g} s")
        one.append(_step_with(k, task, bu, bd, repl, g0))
    groups = []
    if bu != tu:
        groups.append(("user", {"user": tu}))
    groups += [("timing", {k: td[k] for k in _TIMING}),
               ("speed c F s", {k: td[k] for k in ("c", "force", "error_scale")}),
               ("1 - c_tau", {"c_tau": td["c_tau"]})]
    grouped = [_step_with(n, task, bu, bd, r, g0) for n, r in groups]
    chain, acc = [], {}
    for n, r in groups:
        acc.update(r)
        chain.append(_step_with(n, task, bu, bd, acc, g0))
    resid = abs(chain[-1].kd_star - tstep.kd_star)
    taus = (loop_delay(bd), loop_delay(td))
    return KdGapExplanation(
        base=tuple(base), target=tuple(target), base_design=bd, target_design=td,
        base_step=b0, target_step=tstep, one_at_a_time=tuple(one),
        grouped=tuple(grouped), chain=tuple(chain), chain_residual=resid,
        tau=taus, a_star_approx=tuple(math.pi / (2 * t) for t in taus),
        speed=(bd["c"] * bd["force"] * bd["error_scale"],
               td["c"] * td["force"] * td["error_scale"]))


@dataclass(frozen=True)
class DesignFigures:
    """Stability figures of one design (``k_d`` given).

    Attributes
    ----------
    task, user : str
    k_d : float
    a, h : float
        Fixture and operator loop gains (1/s).
    spectral_radius : float
        Of the (lifted) closed loop, per ``dt``.
    time_constant_s : float
        ``-dt / ln rho``: the slowest mode's decay time (s; negative: the
        e-folding time of the growth when unstable).
    dominant_frequency_hz : float
        ``angle(z) / (2 pi dt)`` of the dominant root.
    margins : Margins or None
        :func:`analysis.margins.margins` (stable designs).
    kd_max : float
        Upper end of the stable piece containing 0+.
    dt : float
    """

    task: str
    user: str
    k_d: float
    a: float
    h: float
    spectral_radius: float
    time_constant_s: float
    dominant_frequency_hz: float
    margins: object
    kd_max: float
    dt: float


#: The paper's designs (section IV.B and V.B) and the question what 0.5
#: would do on the path.
PAPER_CHOICES = (("rcm", "perfect", 0.5), ("path", "human", 0.08),
                 ("rcm", "human", 0.08), ("path", "human", 0.5),
                 ("path", "perfect", 0.5))


def design_figures(task, user, k_d, *, with_margins=True):
    """Margins, spectral radius and time constant of one design.

    Parameters
    ----------
    task, user : str
    k_d : float
        In [0, 1); the other keywords are :func:`models.params.paper_design`.
    with_margins : bool
        Compute :func:`analysis.margins.margins` (stable designs only).

    Returns
    -------
    DesignFigures

    Examples
    --------
    >>> f = design_figures("path", "human", 0.5, with_margins=False)
    >>> round(f.spectral_radius, 4), round(f.time_constant_s * 1e3, 1)
    (1.9684, -49.2)
    """
    import symbolic

    d = paper_design(task, user, k_d=k_d)
    pa = symbolic.plant_arrays(task, user, **d)
    lam = np.linalg.eigvals(pa.A)
    i = int(np.argmax(np.abs(lam)))
    rho = float(abs(lam[i]))
    a, h = symbolic.loop_gains(task, user, c=d["c"], c_tau=d["c_tau"], k_d=k_d,
                               force=d["force"], human_gain=d["human_gain"],
                               error_scale=d["error_scale"])
    m = None
    if with_margins and rho < 1.0:
        from .margins import margins

        m = margins(task, user, **d)
    design = dict(d)
    design.pop("k_d")
    return DesignFigures(task=task, user=user, k_d=float(k_d), a=float(a), h=float(h),
                         spectral_radius=rho,
                         time_constant_s=-pa.dt / math.log(rho) if rho != 1 else math.inf,
                         dominant_frequency_hz=abs(float(np.angle(lam[i]))) / (2 * math.pi * pa.dt),
                         margins=m, kd_max=_kd_star(task, user, design), dt=pa.dt)


def plot_kd_gap(expl, axes=None, *, split=None):
    """Bar chart of a :class:`KdGapExplanation` and its cumulative chain.

    Parameters
    ----------
    expl : KdGapExplanation
    axes : pair of matplotlib Axes, optional
        Left: the unit-invariant split when ``split`` is given (green, on
        top: ``ln a*`` against ``-ln b``), then ``ln(g*/g*_base)`` of the
        groups (orange) and of each keyword replaced one at a time (grey:
        not unit-invariant), the total dashed.  Right: the stable limit
        ``k_d*`` along the cumulative chain (logit scale).
    split : analysis.paper_readings.GapSplit, optional
        :func:`analysis.paper_readings.kd_gap_split` of the same designs.

    Returns
    -------
    list of matplotlib artists
    """
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter

    ax, bx = axes
    arts = []
    rows = []   # (label, value, colour, note)
    if split is not None:
        rows += [("a*: timing, operator", split.log_a_ratio, "C2",
                  f"a* {split.a_star[0]:.4g} -> {split.a_star[1]:.4g} /s"),
                 ("1/b: gain per unit g", -split.log_b_ratio, "C2",
                  f"b {split.b[0]:.4g} -> {split.b[1]:.4g} /s (u in px: assumed)")]
    rows += [(f"[{st.name}]", st.log_ratio, "C1", f"k_d* = {st.kd_star:.4g}")
             for st in expl.grouped]
    rows += [(st.name, st.log_ratio, "0.6", f"k_d* = {st.kd_star:.4g}")
             for st in expl.one_at_a_time]
    y = np.arange(len(rows))[::-1]
    vals = [v if math.isfinite(v) else 0.0 for _, v, _, _ in rows]
    arts.append(ax.barh(y, vals, color=[c for _, _, c, _ in rows]))
    for yi, (_, _, _, note), v in zip(y, rows, vals):
        arts.append(ax.annotate(note, (max(v, 0.0), yi), xytext=(3, 0),
                                textcoords="offset points", va="center", ha="left",
                                fontsize=7))
    arts.append(ax.axvline(expl.total_log_ratio, color="k", ls="--", lw=0.8,
                           label=f"total ln(g*_target/g*_base) = {expl.total_log_ratio:.2f}"))
    arts.append(ax.axvline(0.0, color="k", lw=0.5))
    lo, hi = min(vals + [0.0]), max(vals + [expl.total_log_ratio])
    ax.set_xlim(lo - 0.05 * (hi - lo), hi + 0.45 * (hi - lo))  # room for the notes
    ax.set_yticks(y)
    ax.set_yticklabels([r[0] for r in rows], fontsize=8)
    ax.set_xlabel(r"$\ln(g^*/g^*_{base})$, $g = k_d/(1-k_d)$")
    (bt, bu), (tt, tu) = expl.base, expl.target
    ax.set_title(f"{bt}/{bu} -> {tt}/{tu}\n" + (
        "green: unit-invariant split; orange: [groups]; grey: one keyword at a time "
        "(not unit-invariant)" if split is not None else
        "orange: [groups]; grey: one keyword at a time (not unit-invariant)"), fontsize=8)
    ax.legend(fontsize=7, loc="center right")
    kd = [expl.base_step.kd_star] + [st.kd_star for st in expl.chain]
    lab = [f"{bt}/{bu}"] + ["+ " + st.name for st in expl.chain]
    x = np.arange(len(kd))
    arts += bx.plot(x, kd, "o-", color="C2")
    for xi, k in zip(x, kd):
        arts.append(bx.annotate(f"{k:.4g}", (xi, k), xytext=(4, -10),
                                textcoords="offset points", fontsize=8))
    bx.set_yscale("logit")
    bx.yaxis.set_major_locator(FixedLocator([0.1, 0.2, 0.5, 0.8, 0.9, 0.99, 0.999]))
    bx.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    bx.yaxis.set_minor_formatter(NullFormatter())
    bx.set_xticks(x)
    bx.set_xticklabels(lab, fontsize=8, rotation=20)
    bx.set_ylabel(r"stable limit $k_d^*$ (logit scale)")
    bx.set_title("cumulative replacement (exact linear boundary)", fontsize=9)
    return arts
