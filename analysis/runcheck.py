r"""A simulation run read beside its linear analysis (:func:`check_run`).

The simulator reports whether a run *diverged* (its error left the bound).
An unstable linearised design need not diverge: the fixture law's normal
velocity falls with the error (straight path, perfect user:
``v_n = c (1 - c_tau) F g u / (1 + g^2 u^2)``, eqs. 8, 11), so the growing
mode is bounded, and the run settles into a limit cycle whose describing
function balances the loop at the frequency of the linear stability boundary
(for ``phi(u) = u / (1 + g^2 u^2)``, ``N(A) = 2 (1 - 1/sqrt(1 + x^2)) / x^2``
with ``x = g A``, and ``N(A) g = g*``; tested against the simulator in
tests/test_runcheck.py).  "Not diverged" alone then reads as "fine" when
it is not.  :func:`check_run` puts the linear spectral radius of the run's
design beside the run and names what the run shows:

``"diverged"``
    The error left the divergence bound.
``"limit_cycle"``
    The linearised design is unstable and the error settled into a
    sustained oscillation (amplitude and frequency in ``oscillation``).
``"growing"``
    The linearised design is unstable and the oscillation was still growing
    at the end of the run.
``"bounded_unstable"``
    The linearised design is unstable; the run stayed bounded without a
    sinusoidal limit cycle (irregular oscillation, or the run did not excite
    the unstable mode: ``oscillation.rms`` says how large it was).
``"sustained_oscillation"``
    The linearised design is stable, yet the error oscillates steadily:
    forced (tremor, sensor noise, curvature) or a nonlinear effect; the run
    cannot tell which.
``"settled"``
    The linearised design is stable and no sustained oscillation was found.

The linear model is :func:`symbolic.plant_arrays` at the run's canonical
keywords (``result.params``; the operator's arm impedance when the
simulated operator has one; the run's force filter, virtual mass and velocity
lag, as ``velocity_bandwidth_hz = 1/(2 pi velocity_lag)``): it leaves out the
path's curvature, tremor and noise, so a marginal design (spectral radius
within a few 1e-3 of 1) may read differently in the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RunCheck", "check_run"]

#: Verdicts of :func:`check_run`.
VERDICTS = ("diverged", "limit_cycle", "growing", "bounded_unstable",
            "sustained_oscillation", "settled")


@dataclass(frozen=True)
class RunCheck:
    """A simulation run beside its linear analysis (:func:`check_run`).

    Attributes
    ----------
    verdict : str
        One of :data:`VERDICTS` (module docstring).
    linear_spectral_radius : float
        Spectral radius of the linearised closed loop of the run's design
        (per model step ``dt``).
    linear_stable : bool
        ``linear_spectral_radius < 1`` (where that verdict is not proved
        and the certified one of :func:`analysis.loop_spectral_radius`
        differs, the certified one).
    dt : float
        Step of the linear model (s; the sensor frame for the path).
    diverged : bool
        The simulator's flag.
    oscillation : models.simulate.Oscillation
        What the recorded error shows over the last half of the run.
    note : str
        One sentence for a reader: what the verdict means for this run.
    linear_proved : bool
        ``linear_stable`` is proved (:func:`analysis.loop_spectral_radius`
        with ``verdict=True``: a certified radius or zero count on the
        closed-form characteristic polynomial; where the linear model has no
        closed form (the controller's elements, the velocity lag: the radius
        is then an eigenvalue one) a power or Stein certificate of the
        closed-loop matrix, :mod:`analysis.matrix_verdict`).  Where none holds (a radius
        within rounding of 1, an ill-conditioned eigenbasis) False, and the
        note says "not proved".
    """

    verdict: str
    linear_spectral_radius: float
    linear_stable: bool
    dt: float
    diverged: bool
    oscillation: object
    note: str
    linear_proved: bool = False

    @property
    def limit_cycle(self):
        """``{"amplitude", "frequency_hz", ...}`` of a limit cycle, else None."""
        if self.verdict != "limit_cycle":
            return None
        o = self.oscillation
        return dict(amplitude=o.amplitude, frequency_hz=o.frequency_hz,
                    cycles=o.cycles, envelope_ratio=o.envelope_ratio,
                    window_s=list(o.window_s))

    def as_dict(self):
        """A JSON-friendly dict (``limit_cycle`` None unless one was found)."""
        return dict(verdict=self.verdict,
                    linear_spectral_radius=self.linear_spectral_radius,
                    linear_stable=self.linear_stable, linear_proved=self.linear_proved,
                    linear_dt=self.dt,
                    limit_cycle=self.limit_cycle,
                    oscillation=self.oscillation.as_dict(), note=self.note)


def _linear_radius(result):
    import symbolic

    from .stability import DESIGN_KEYWORDS

    kw = {k: float(np.asarray(v)) for k, v in result.params.items()
          if k in DESIGN_KEYWORDS}
    human = result.options.get("human") if result.user == "human" else None
    if human is not None:
        for k in ("arm_mass", "arm_damping", "arm_stiffness"):
            if getattr(human, k, 0.0):
                kw[k] = float(getattr(human, k))
        if any(k in kw for k in ("arm_mass", "arm_damping", "arm_stiffness")):
            kw["lever_arm"] = float(human.lever_arm)
    # the controller's own dynamics (models.controller.Controller) and the
    # robot's velocity lag (bandwidth 1/(2 pi tau)) are in the linear model
    ctl = result.options.get("controller")
    if ctl is not None:
        if ctl.force_filter_hz is not None:
            kw["force_filter_hz"] = ctl.force_filter_hz
        if ctl.virtual_mass:
            kw["virtual_mass"] = ctl.virtual_mass
    robot = result.options.get("robot")
    if robot is not None and robot.velocity_lag > 0:
        kw["velocity_bandwidth_hz"] = 1.0 / (2.0 * math.pi * robot.velocity_lag)
    pa = symbolic.plant_arrays(result.task, result.user, kind="closed", **kw)
    return float(np.max(np.abs(np.linalg.eigvals(pa.A)))), float(pa.dt), kw


def _linear_verdict(task, user, kw):
    """``(stable, proved)`` of the linear design by the certified routes
    (:func:`analysis.loop_spectral_radius`, ``verdict=True``); ``(None,
    False)`` where they do not apply."""
    from .spectral import loop_spectral_radius

    try:
        _, _, v = loop_spectral_radius(task, user, verdict=True, **kw)
    except (ValueError, TypeError):
        return None, False
    return bool(v.stable), bool(v.proved)


def check_run(result, index=None, **options):
    """Read a simulation run beside its linearised design.

    Parameters
    ----------
    result : models.simulate.SimulationResult
        A run of :func:`models.simulate.simulate`.
    index : int or tuple, optional
        The member of a batch (required for a batch).
    **options
        Keywords of :func:`models.simulate.detect_oscillation`.

    Returns
    -------
    RunCheck

    Raises
    ------
    ValueError
        For a batch without ``index``.

    Examples
    --------
    The autonomous path with the paper's cone gain 0.5 (unstable on the
    path): the run does not diverge, it settles into a limit cycle.

    >>> from models.simulate import simulate
    >>> r = simulate("path", "perfect", k_d=0.5, path="line",
    ...              initial_error=2e-5, duration=10.0)
    >>> c = check_run(r)
    >>> bool(r.diverged), c.verdict, round(c.linear_spectral_radius, 3)
    (False, 'limit_cycle', 1.969)
    >>> round(c.limit_cycle["frequency_hz"], 1)
    4.5
    """
    r = result if index is None else result.member(index)
    if r.batch_shape:
        raise ValueError("check_run() needs a single member: pass index=")
    rho, dt, kw = _linear_radius(r)
    osc = r.oscillation(**options)
    stable = rho < 1.0
    stable_p, proved = _linear_verdict(r.task, r.user, kw)
    if proved and stable_p != stable:  # eigenvalues on the wrong side of 1
        stable = stable_p
    diverged = bool(r.diverged)
    unit = r.error_unit
    lin = (f"the linearised design is {'stable' if stable else 'UNSTABLE'} "
           f"(spectral radius {rho:.4g} per {dt:.4g} s"
           + ("" if proved else "; not proved: no certificate holds (radius within "
              "rounding of 1, or an ill-conditioned eigenbasis)") + ")")
    if diverged:
        t = float(r.divergence_time)
        verdict, note = "diverged", (
            f"the error left the divergence bound at t = {t:.3f} s; {lin}")
    elif not stable and osc.sustained:
        verdict, note = "limit_cycle", (
            f"{lin}; the law's falling normal gain bounds the growth: limit "
            f"cycle of amplitude {osc.amplitude:.3g} {unit} at "
            f"{osc.frequency_hz:.4g} Hz (not 'stable')")
    elif not stable and math.isfinite(osc.envelope_ratio) and \
            osc.envelope_ratio > 1.0 and osc.reason.startswith("still growing"):
        verdict, note = "growing", (
            f"{lin}; the oscillation was still growing at the end of the run "
            f"(envelope ratio {osc.envelope_ratio:.3g} over the last half)")
    elif not stable:
        verdict, note = "bounded_unstable", (
            f"{lin}; the run stayed bounded without a sinusoidal limit cycle "
            f"(rms {osc.rms:.3g} {unit} about the slow part over the last "
            f"half: {osc.reason}); not 'stable'")
    elif osc.sustained:
        verdict, note = "sustained_oscillation", (
            f"{lin}; yet the error oscillates steadily ({osc.amplitude:.3g} "
            f"{unit} at {osc.frequency_hz:.4g} Hz): forced (tremor, noise, "
            f"curvature) or nonlinear")
    else:
        verdict, note = "settled", (
            f"{lin}; no sustained oscillation ({osc.reason})")
    return RunCheck(verdict=verdict, linear_spectral_radius=rho,
                    linear_stable=bool(stable), dt=dt, diverged=diverged,
                    oscillation=osc, note=note, linear_proved=proved)
