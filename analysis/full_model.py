r"""What the full simulator adds to the linear model: the operator's extras.

:func:`analysis.validate.validate_boundaries` with ``model="full"`` locates
the stability boundary in ``k_d`` of the *full* simulator (sine path,
joint-space Euler on the cone, the documented operator with tremor and push
variation) by twin runs: two members with the same seed, one started on the
reference and one ``e0`` off it; their error difference follows the
linearisation of the full simulator about its own (forced, time-varying)
trajectory, and the growth criterion of :func:`~analysis.validate.classify_growth`
applies to it unchanged.

:func:`operator_extras_effect` repeats that search for the cooperative
cases with the operator's extras switched on one at a time (and the passive
arm of van Beek et al. 2015 added), so that each shift of the boundary
against the exact linear one is attributed to its cause.

Frozen-gain prediction of the push variation
--------------------------------------------
The push magnitude ``F(t) = F_0 (1 + p(t))`` (three slow sinusoids, see
:class:`models.users.HumanModel`) scales the fixture's loop gains.  When it
varies slowly against the loop's own time constants, the loop at time ``t``
is the frozen linear loop at ``g F(t) / F_0``, growing per sample at
``r(t) = sigma ln(g F(t) / (g^* F_0))`` near the boundary ``g^*`` (``sigma``
the slope ``d ln rho / d ln g``).  The growth criterion fits a straight line
to ``ln E`` over the measured part ``[t_0, t_1]``; the least-squares slope of
the integral of ``r`` is the average of ``r`` with the parabolic weight
``w(t) = 6 (t - t_0)(t_1 - t) / (t_1 - t_0)^3``.  It vanishes at

.. math::

    \ln \frac{g_\mathrm{sim}}{g^*} = -\int_{t_0}^{t_1} w(t)\,
    \ln\frac{F(t)}{F_0}\, dt ,

the prediction of :func:`frozen_push_shift` (no simulation; the push of the
seed the validation runs with).  It is an approximation: it neglects the
loop's memory (a few time constants) against the push's 1-10 s periods.

The arm's own loop
------------------
The passive arm (``HumanModel.arm_*``) pushes back on the tool's motion
along the error direction with ``f_a = -r^2 (M e'' + B e' + K e)`` (the
simulator's backward differences of the true error at the servo rate; ``r``
the lever arm on the cone, 1 on the path).  With the fixture off
(``k_d = 0``) that force meets the non-preferred admittance ``c c_tau``, and
the error obeys, with ``d`` ticks of servo delay and ``a = T c c_tau r^2``,

.. math::

    e_{k+1} - e_k = -a \left[\frac{M}{T^2}(e_{k-d} - 2 e_{k-d-1} + e_{k-d-2})
    + \frac{B}{T}(e_{k-d} - e_{k-d-1}) + K e_{k-d}\right] ,

a loop of its own that the fixture's linear model does not contain.
:func:`arm_admittance_radius` returns its spectral radius: on the cone
(``c = 5`` rad/(N m s), ``r = 0.1`` m) the inertial term alone,
``c c_tau M r^2 / T = 2.5``, makes it unstable at every ``k_d``.  The
linear model has the same loop inside it when given the arm keywords
(:func:`symbolic.plant_arrays`), so its stable set is then empty on the
cone.

Examples
--------
>>> from models.users import HumanModel
>>> s = frozen_push_shift("rcm", HumanModel(), settle_s=0.5, horizon_s=1.7)
>>> -0.05 < s < 0.05
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ExtrasRow", "OPERATOR_VARIANTS", "arm_admittance_radius",
           "frozen_push_shift", "operator_extras_effect", "extras_csv_text",
           "write_extras_csv"]


def _variants():
    from models.users import HumanModel

    H = HumanModel
    return (
        ("documented operator", H()),
        ("no extras (sees the display)", H(push_variation=0.0, tremor=0.0)),
        ("push variation only", H(tremor=0.0)),
        ("tremor only", H(push_variation=0.0)),
        ("canonical (sees the true error)", H.canonical()),
        ("van Beek arm only (sees the display)",
         H(push_variation=0.0, tremor=0.0).with_arm()),
        ("documented operator + van Beek arm", H().with_arm()),
    )


#: Names of the operator variants of :func:`operator_extras_effect`.
OPERATOR_VARIANTS = tuple(name for name, _ in _variants())


def frozen_push_shift(task, human, *, settle_s, horizon_s, seed=0, force=None,
                      samples=4001):
    """Frozen-gain prediction of ``ln(g_sim / g*)`` from the push variation.

    Parameters
    ----------
    task : {"rcm", "path"}
    human : models.users.HumanModel
    settle_s, horizon_s : float
        The measured part ``[settle_s, horizon_s]`` of the run (s).
    seed : int
        Seed of the operator's random draws (the validation's: 0).
    force : float, optional
        Nominal push (default the task's :func:`~models.params.paper_design`).
    samples : int
        Points of the quadrature (trapezoid).

    Returns
    -------
    float
        ``-int w ln(F / F_0) dt`` (module docstring); 0 without push
        variation.

    Raises
    ------
    ValueError
        If ``0 <= settle_s < horizon_s`` does not hold.
    """
    from models.params import paper_design
    from models.users import _HumanSignals

    if not (0.0 <= settle_s < horizon_s and math.isfinite(horizon_s)):
        raise ValueError(f"settle_s={settle_s!r}, horizon_s={horizon_s!r}: need "
                         "0 <= settle_s < horizon_s < inf")
    if human.push_variation == 0:
        return 0.0
    p = paper_design(task, "human")
    F0 = float(p["force"] if force is None else force)
    m = 3 if task == "rcm" else 2
    sig = _HumanSignals(human, np.array([F0]), m, p["servo_period"],
                        [np.random.default_rng(seed)], np.array([0]))
    t = np.linspace(settle_s, horizon_s, samples)
    F = np.array([float(sig.push(x)[0]) for x in t])
    L = horizon_s - settle_s
    w = 6.0 * (t - settle_s) * (horizon_s - t) / L**3
    return -float(np.trapezoid(w * np.log(F / F0), t))


def arm_admittance_radius(task, human=None, **design):
    """Spectral radius of the arm's own loop at ``k_d = 0`` (module docstring).

    Parameters
    ----------
    task : {"rcm", "path"}
    human : models.users.HumanModel, optional
        Default: the documented operator with the van Beek arm.
    **design
        Keywords of :func:`models.params.paper_design` to override (``c``,
        ``c_tau``, ``servo_period``, ``servo_delay``), and the controller's
        ``force_filter_hz``, ``virtual_mass``, ``velocity_bandwidth_hz``
        (then the radius of :func:`symbolic.plant_arrays` at ``k_d = 0``
        with ``K_h = 0``, the closed form below without them).

    Returns
    -------
    float
        Largest root modulus of ``z^(d+3) - z^(d+2) + a (c0 z^2 + c1 z + c2)``
        with ``c0 = M/T^2 + B/T + K``, ``c1 = -2M/T^2 - B/T``, ``c2 = M/T^2``
        (< 1: the arm's loop is stable).

    Examples
    --------
    >>> round(arm_admittance_radius("rcm"), 3), round(arm_admittance_radius("path"), 4)
    (1.789, 0.9995)
    """
    from models.params import paper_design
    from models.users import HumanModel

    if human is None:
        human = HumanModel().with_arm()
    from models.params import CONTROLLER_KEYWORDS

    p = paper_design(task, "human")
    unknown = set(design) - {"c", "c_tau", "servo_period", "servo_delay"} \
        - set(CONTROLLER_KEYWORDS)
    if unknown:
        raise ValueError(f"unknown design keywords {sorted(unknown)} (allowed: c, "
                         "c_tau, servo_period, servo_delay, "
                         + ", ".join(CONTROLLER_KEYWORDS) + ")")
    p.update(design)
    ctl = {k: p.pop(k) for k in CONTROLLER_KEYWORDS if k in p}
    if any(v is not None and v != 0 for v in ctl.values()):
        # the controller's own dynamics: the tick model's radius at k_d = 0
        # without the operator's corrective gain (symbolic.controller)
        from symbolic import plant_arrays

        T = float(p["servo_period"])
        pa = plant_arrays(task, "human", c=p["c"], c_tau=p["c_tau"], k_d=0.0,
                          force=p["force"], servo_period=T,
                          servo_delay=p["servo_delay"], sensor_period=T,
                          sensor_latency=0.0, human_gain=0.0, human_delay=0.0,
                          error_scale=p["error_scale"], arm_mass=human.arm_mass,
                          arm_damping=human.arm_damping,
                          arm_stiffness=human.arm_stiffness,
                          lever_arm=human.lever_arm, **ctl)
        return float(np.max(np.abs(np.linalg.eigvals(pa.A))))
    from models._checks import check_range, check_time, whole_multiple

    check_range(p["c"], "c", 0.0, None, lo_open=True, hi_open=True)
    check_range(p["c_tau"], "c_tau", 0.0, 1.0, lo_open=False, hi_open=False)
    T = check_time(p["servo_period"], "servo_period", positive=True)
    d = whole_multiple(check_time(p["servo_delay"], "servo_delay", positive=False), T,
                       name="servo_delay", unit_name="servo_period")
    r2 = human.lever_arm ** 2 if task == "rcm" else 1.0
    a = T * float(p["c"]) * float(p["c_tau"]) * r2
    M, B, K = human.arm_mass, human.arm_damping, human.arm_stiffness
    poly = np.zeros(d + 4)
    poly[0], poly[1] = 1.0, -1.0
    for j, coef in enumerate((M / T**2 + B / T + K, -2.0 * M / T**2 - B / T, M / T**2)):
        poly[d + 1 + j] += a * coef
    return float(np.max(np.abs(np.roots(poly))))


@dataclass(frozen=True)
class ExtrasRow:
    """The full simulator's boundary with one operator variant.

    Attributes
    ----------
    variant : str
    task, label : str
        The case (cooperative user).
    kd_linear, kd_simulated : float
        Exact linear and full-simulator boundaries (nan if not found).
    shift_g : float
        ``ln(g_sim / g*)`` (nan if not found).
    frozen_push_prediction : float
        :func:`frozen_push_shift` over the case's measured part.
    note : str
        Why the search found no transition, if it did not.
    """

    variant: str
    task: str
    label: str
    kd_linear: float
    kd_simulated: float
    shift_g: float
    frozen_push_prediction: float
    note: str = ""

    def as_dict(self):
        """The row under the column names of ``validation_extras.csv``."""
        return dict(zip(_EXTRAS_COLUMNS, (
            self.variant, self.task, self.label, self.kd_linear, self.kd_simulated,
            self.shift_g, self.frozen_push_prediction, self.note)))


def operator_extras_effect(cases=None, *, variants=None, resolution=0.005, **kw):
    """Full-simulator boundaries with the operator's extras one at a time.

    Parameters
    ----------
    cases : sequence of analysis.validate.ValidationCase, optional
        Cooperative cases (default: both tasks at the paper's design).
    variants : sequence of (str, HumanModel), optional
        Default: the documented operator, no extras, push variation only,
        tremor only, the canonical operator (sees the true error), the van
        Beek arm alone and with the documented operator
        (:data:`OPERATOR_VARIANTS`).  With an arm, the linear boundary
        includes it (``symbolic.plant_arrays(arm_mass=...)``).
    resolution : float
        As :func:`analysis.validate.validate_boundaries`.
    **kw
        Further keywords of :func:`~analysis.validate.validate_boundaries`.

    Returns
    -------
    list of ExtrasRow
    """
    from ._common import _g_from_kd
    from .validate import ValidationCase, validate_boundaries

    if cases is None:
        cases = (ValidationCase.make("path", "human"), ValidationCase.make("rcm", "human"))
    for c in cases:
        if not isinstance(c, ValidationCase) or c.user != "human":
            raise ValueError(f"cases contains {c!r}: cooperative ValidationCase "
                             "objects are needed (the extras are the operator's)")
    rows = []
    for name, human in (_variants() if variants is None else variants):
        res = validate_boundaries(cases, resolution=resolution, model="full",
                                  human=human, **kw)
        for c in res.cases:
            ks, kl = c.simulated_boundary, c.linear_boundary
            shift = math.log(_g_from_kd(ks) / _g_from_kd(kl)) if math.isfinite(ks) \
                else math.nan
            pred = frozen_push_shift(c.case.task, human, settle_s=c.settle_s,
                                     horizon_s=c.horizon_s,
                                     force=c.case.design()["force"])
            rows.append(ExtrasRow(name, c.case.task, c.case.label, kl, ks, shift,
                                  pred, c.note))
        for x in res.excluded:
            rows.append(ExtrasRow(name, x.case.task, x.case.label, math.nan,
                                  math.nan, math.nan, math.nan, x.reason))
    return rows


_EXTRAS_COLUMNS = ("variant", "task", "label", "kd_linear", "kd_simulated",
                   "shift_ln_g", "frozen_push_prediction_ln_g", "note")


def extras_csv_text(rows):
    """CSV text of :func:`operator_extras_effect` rows (empty fields for
    undefined numbers)."""
    import csv
    import io

    from .validate import _num

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_EXTRAS_COLUMNS)
    for r in rows:
        w.writerow([v if isinstance(v, str) else _num(v) for v in r.as_dict().values()])
    return buf.getvalue()


def write_extras_csv(rows, path):
    """Write :func:`extras_csv_text` to ``path`` atomically; returns the path."""
    from .io import atomic_write_text

    return atomic_write_text(path, extras_csv_text(rows))
