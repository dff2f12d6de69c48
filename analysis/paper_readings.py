r"""Readings of the paper's reported numbers and remarks, and what each implies.

The paper leaves open how two of its quantities are defined; each reading
changes a conclusion, so both are computed here and reported side by side.

The error "in pixels" of Tables I-II
------------------------------------
Section V: "1 pixel equals 0.002 mm^2"; the tables give "Avg. Error
[Pixels]".  Two readings:

* **area** (reading A): the area between the tool's trajectory and the path
  from the start to the end point, in units of the pixel area; the mean
  distance is ``px * 0.002 mm^2 / arc`` (161.3 mm of arc);
* **per-frame sum** (reading B): the sum over the 30 Hz camera frames of the
  tool's pixel distance from the path; the mean distance is
  ``px * 0.0447 mm / (30 /s * time)``, with the paper's own time of the cell.

:func:`error_readings` converts the paper's cells both ways and sets them
beside the simulator's mean distance (area over arc length).

The gap between the cone's and the path's ``k_d`` limits
--------------------------------------------------------
The linear loop gain is ``a = b g`` with ``b = c (1 - c_tau) F s`` (1/s per
unit ``g = k_d / (1 - k_d)``) and ``s`` the unit of the measured error
(error units per metre or radian); the stable limit is ``g* = a* / b``.  The
critical loop gain ``a*`` (1/s) is set by the timing (sampling, latency,
servo delay), the operator's loop and the cone's rotating frame, and does
not depend on the unit in which ``u`` of eq. (11) is counted; ``b`` and
``g*`` scale with it.  So

.. math::

    \ln\frac{g^*_2}{g^*_1} = \underbrace{\ln\frac{a^*_2}{a^*_1}}_{\text{timing,
    operator: unit-free}} \; - \; \underbrace{\ln\frac{b_2}{b_1}}_{\text{gain
    per unit } g\text{: depends on } s}

is an exact, order-free split (unlike replacing one keyword at a time, where
``c`` alone changes ``b`` by 1250 on the path and "explains" -100 % of the
gap).  :func:`kd_gap_split` computes it, and the path's limit for other
units of ``u`` (``a*`` recomputed, not assumed invariant).

Examples
--------
>>> x = kd_gap_split()
>>> print(f"{x.log_ratio:.3f} = {x.log_a_ratio:.3f} + {-x.log_b_ratio:.3f}")
7.132 = 2.302 + 4.830
>>> print(", ".join(f"{u.unit}: {u.kd_star_base:.6f}" for u in x.units))
px (22360.68 /m): 0.193404, mm (1000 /m): 0.842807, m (1 /m): 0.999814
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from models.params import CAMERA_PERIOD, PIXEL_AREA, PIXEL_PITCH, paper_design

__all__ = ["PAPER_TABLES", "ErrorReadings", "GapSplit", "UnitChoice", "ConeGainRanges",
           "cone_gain_ranges", "error_readings", "kd_gap_split"]

#: The paper's Tables I and II (section V): rows of (c_tau, time mean (s),
#: time std (s), error mean (px), error std (px)).  Table II's first error
#: is printed "59 069" (read 59.069, as the other cells' three decimals).
PAPER_TABLES = {
    1: ((0.0, 12.771, 0.344, 1508.7, 211.977),
        (0.3, 12.221, 0.106, 288.090, 66.945),
        (0.6, 14.091, 0.809, 288.840, 43.267)),
    2: ((0.0, 12.023, 0.069, 59.069, 4.320),
        (0.3, 12.025, 0.069, 89.774, 13.668),
        (0.6, 13.035, 1.124, 176.550, 29.669)),
}


@dataclass(frozen=True)
class ErrorReadings:
    """One of the paper's tables under both readings of its error.

    Attributes
    ----------
    table : int
        1 (open loop) or 2 (closed loop, ``k_d = 0.08``).
    c_tau : ndarray
    paper_px : ndarray
        The paper's "Avg. Error [Pixels]".
    area_distance_m : ndarray
        Mean distance under reading A, ``px * PIXEL_AREA / arc`` (m).
    frame_sum_distance_m : ndarray
        Mean distance under reading B, ``px * PIXEL_PITCH / (time / frame)``
        (m), with the paper's time of the cell.
    ours_distance_m : ndarray or None
        The simulator's mean distance (area over arc length, m), if given.
    arc_length_m : float
    """

    table: int
    c_tau: np.ndarray
    paper_px: np.ndarray
    area_distance_m: np.ndarray
    frame_sum_distance_m: np.ndarray
    ours_distance_m: np.ndarray | None
    arc_length_m: float

    @property
    def ratio_area(self):
        """Ours over the paper's, reading A (None without ours)."""
        return None if self.ours_distance_m is None else \
            self.ours_distance_m / self.area_distance_m

    @property
    def ratio_frame_sum(self):
        """Ours over the paper's, reading B (None without ours)."""
        return None if self.ours_distance_m is None else \
            self.ours_distance_m / self.frame_sum_distance_m


def error_readings(table, ours_distance_m=None, *, arc_length_m=None,
                   frame_period=CAMERA_PERIOD):
    """The paper's table ``table`` as mean distances under both readings.

    Parameters
    ----------
    table : {1, 2}
    ours_distance_m : array_like of 3 floats, optional
        The simulator's mean distances (m) for ``c_tau`` = 0, 0.3, 0.6.
    arc_length_m : float, optional
        Arc length from the start to the end point (m); default the
        default :class:`models.tasks.SinePath`'s, 161.3 mm.
    frame_period : float, optional
        Camera frame period (s), default 1/30.

    Returns
    -------
    ErrorReadings

    Examples
    --------
    >>> r = error_readings(2)
    >>> print(np.round(r.frame_sum_distance_m * 1e3, 4), np.round(r.area_distance_m * 1e3, 5))
    [0.0073 0.0111 0.0202] [0.00073 0.00111 0.00219]
    """
    if table not in PAPER_TABLES:
        raise ValueError(f"table={table!r} is not one of {tuple(PAPER_TABLES)}")
    if arc_length_m is None:
        from models.tasks import SinePath

        p = SinePath()
        arc_length_m = float(p.arc_length(p.start, p.end))
    if not (arc_length_m > 0 and math.isfinite(arc_length_m)):
        raise ValueError(f"arc_length_m={arc_length_m!r} is outside (0, inf) m")
    if not (frame_period > 0 and math.isfinite(frame_period)):
        raise ValueError(f"frame_period={frame_period!r} is outside (0, inf) s")
    rows = np.array(PAPER_TABLES[table], dtype=float)
    ct, time, px = rows[:, 0], rows[:, 1], rows[:, 3]
    ours = None
    if ours_distance_m is not None:
        ours = np.asarray(ours_distance_m, dtype=float)
        if ours.shape != ct.shape:
            raise ValueError(f"ours_distance_m has shape {ours.shape}; needs {ct.shape}")
    return ErrorReadings(table=table, c_tau=ct, paper_px=px,
                         area_distance_m=px * PIXEL_AREA / arc_length_m,
                         frame_sum_distance_m=px * PIXEL_PITCH / (time / frame_period),
                         ours_distance_m=ours, arc_length_m=float(arc_length_m))


@dataclass(frozen=True)
class UnitChoice:
    """The base design's limit with its error counted in another unit.

    Attributes
    ----------
    unit : str
        Label (``"px (22360.68 /m)"``).
    error_scale : float
        Error units per metre.
    kd_star_base, g_star_base : float
        The base's limit with that unit.
    a_star_base : float
        Its critical loop gain (1/s), recomputed (the tests check that it
        does not change with the unit).
    log_ratio : float
        ``ln(g*_target / g*_base)`` with that unit: negative when the base
        tolerates the larger ``k_d``.
    """

    unit: str
    error_scale: float
    kd_star_base: float
    g_star_base: float
    a_star_base: float
    log_ratio: float


@dataclass(frozen=True)
class GapSplit:
    """Unit-invariant split of ``ln(g*_target / g*_base)``.

    Attributes
    ----------
    base, target : (str, str)
    kd_star : (float, float)
        The two limits.
    a_star : (float, float)
        Critical loop gains (1/s).
    b : (float, float)
        Loop gain per unit ``g``, ``c (1 - c_tau) F s`` (1/s).
    log_ratio, log_a_ratio, log_b_ratio : float
        ``ln(g*_t/g*_b) = ln(a*_t/a*_b) - ln(b_t/b_b)``.
    a_star_no_operator : float
        The base's ``a*`` with the operator removed (1/s): the operator's
        share of ``ln a*`` is ``ln(a*_base / a_star_no_operator)``.
    speed_ratio, compliance_ratio : float
        ``b_t/b_b`` split into the reference speed in error units ``c F s``
        and ``1 - c_tau``.
    units : tuple of UnitChoice
        The base's limit for the path error in pixels, mm and m.
    """

    base: tuple
    target: tuple
    kd_star: tuple
    a_star: tuple
    b: tuple
    log_ratio: float
    log_a_ratio: float
    log_b_ratio: float
    a_star_no_operator: float
    speed_ratio: float
    compliance_ratio: float
    units: tuple

    @property
    def share_timing(self):
        """Share of ``ln a*`` (timing and operator) in the total."""
        return self.log_a_ratio / self.log_ratio

    @property
    def share_gain(self):
        """Share of ``-ln b`` (gain per unit ``g``) in the total."""
        return -self.log_b_ratio / self.log_ratio


def _limit(task, user, design):
    from .stability import StabilityWarning, stable_kd_intervals

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        s = stable_kd_intervals(task, user, **design)
    ups = [hi for lo, hi in s.intervals if lo <= 1e-12]
    return ups[0] if ups else math.nan


def _b(d):
    return d["c"] * (1.0 - d["c_tau"]) * d["force"] * d["error_scale"]


def kd_gap_split(base=("path", "human"), target=("rcm", "perfect"),
                 units=(("px", None), ("mm", 1e3), ("m", 1.0))):
    """Split the gap of two ``k_d`` limits into timing and gain per unit ``g``.

    Parameters
    ----------
    base, target : (str, str)
        ``(task, user)`` of :func:`models.params.paper_design`.
    units : sequence of (str, float or None)
        Labels and error scales (per m) of the base's error to recompute its
        limit with; ``None`` is the design's own.

    Returns
    -------
    GapSplit
    """
    bd, td = paper_design(*base), paper_design(*target)
    bd.pop("k_d")
    td.pop("k_d")
    kb, kt = _limit(*base, bd), _limit(*target, td)
    gb, gt = kb / (1 - kb), kt / (1 - kt)
    bb, bt = _b(bd), _b(td)
    ab, at = bb * gb, bt * gt
    if base[1] == "human":
        d0 = dict(bd, human_gain=0.0, human_delay=0.0)
        a0 = bb * (lambda k: k / (1 - k))(_limit(base[0], "perfect", d0))
    else:
        a0 = ab
    out = []
    for label, s in units:
        d = dict(bd)
        if s is not None:
            d["error_scale"] = float(s)
        k = _limit(*base, d)
        g = k / (1 - k)
        out.append(UnitChoice(unit=f"{label} ({d['error_scale']:.7g} /m)",
                              error_scale=d["error_scale"], kd_star_base=k, g_star_base=g,
                              a_star_base=_b(d) * g, log_ratio=math.log(gt / g)))
    speed = (td["c"] * td["force"] * td["error_scale"]) / (bd["c"] * bd["force"]
                                                            * bd["error_scale"])
    return GapSplit(base=tuple(base), target=tuple(target), kd_star=(kb, kt), a_star=(ab, at),
                    b=(bb, bt), log_ratio=math.log(gt / gb), log_a_ratio=math.log(at / ab),
                    log_b_ratio=math.log(bt / bb), a_star_no_operator=a0,
                    speed_ratio=speed, compliance_ratio=(1 - td["c_tau"]) / (1 - bd["c_tau"]),
                    units=tuple(out))


@dataclass(frozen=True)
class ConeGainRanges:
    """Stable ``k_d`` on the cone in the paper's two modes.

    Attributes
    ----------
    kd_star : dict
        ``{"perfect": k*, "human": k*, "human + arm": k* or nan}``.
    g_star : dict
        The same as ``g``.
    arm : tuple
        The arm impedance used (kg, N s/m, N/m) and lever arm (m).
    """

    kd_star: dict
    g_star: dict
    arm: tuple


def cone_gain_ranges(arm=None, lever_arm=0.1):
    """The cone's stable ``k_d`` limits: autonomous, operator, operator + arm.

    Parameters
    ----------
    arm : (float, float, float), optional
        Arm mass (kg), damping (N s/m), stiffness (N/m); default
        :data:`models.users.ARM_VAN_BEEK_2015`.
    lever_arm : float, optional
        Remote centre to hand (m), default 0.1.

    Returns
    -------
    ConeGainRanges
        ``nan`` where no stable piece contains ``k_d = 0+``.
    """
    from models.users import ARM_VAN_BEEK_2015

    arm = ARM_VAN_BEEK_2015 if arm is None else tuple(float(x) for x in arm)
    out = {}
    for name, user, extra in (("perfect", "perfect", {}), ("human", "human", {}),
                              ("human + arm", "human",
                               dict(arm_mass=arm[0], arm_damping=arm[1],
                                    arm_stiffness=arm[2], lever_arm=lever_arm))):
        d = paper_design("rcm", user)
        d.pop("k_d")
        d.update(extra)
        out[name] = _limit("rcm", user, d)
    return ConeGainRanges(kd_star=out,
                          g_star={k: (v / (1 - v) if math.isfinite(v) else math.nan)
                                  for k, v in out.items()},
                          arm=tuple(arm) + (float(lever_arm),))
