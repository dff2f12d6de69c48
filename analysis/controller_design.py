r"""Controller settings as design variables: filter, virtual mass, velocity loop.

The operator's arm can destabilise the admittance loop on its own (issue 13:
the paper's cooperative cone with the van Beek 2015 arm has spectral radius
1.789 at every ``k_d``).  A force-sensor low-pass (``force_filter_hz``) or a
rendered inertia (``virtual_mass``) or a slower velocity loop
(``velocity_bandwidth_hz``) stabilise it, at a cost in transparency: the
tool answers the operator's force more slowly.  :func:`recommend_controller`
scans one of the three over a range, finds where the margin requirements of
:func:`analysis.design.recommend_kd` can be met, and tabulates the cost
(:func:`analysis.design.recommend_kd` delegates here when one of the three
is given as a range).

Feasibility at a setting
------------------------
A setting is *feasible* when some ``k_d`` is stable with the two-sided gain
margin ``min_gain_margin`` at every grid force (the exact stable ``k_d`` sets
of :func:`analysis.stable_kd_intervals`, intersected as in
:func:`analysis.design.recommend_kd`); with ``k_d`` given, when that ``k_d``
is.  The boundary between a feasible and an infeasible grid value is located
by bisection on ``log`` of the variable (relative ``_VAR_RTOL``).  With
``min_gain_margin=1``, one force and ``k_d`` given, the boundary is a
crossing of :func:`analysis.stable_intervals` over the same parameter
(tested).  Phase and delay margins are checked only by the full
:func:`analysis.design.recommend_kd` run at the recommended setting.

Transparency cost
-----------------
Along the preferred direction ``D`` the robot's velocity answers the hand
force through the element (:func:`analysis.passivity.hand_port`,
``direction="preferred"``).  The three elements are first-order lags there,
in exact zero-order-hold form

.. math::  \frac{y}{u}(z) = \frac{\beta}{1 - (1 - \beta) z^{-1}},\qquad
           \beta_f = 1 - e^{-2\pi f_c T},\quad
           \beta_m = 1 - e^{-T/(m_v c)},\quad
           \alpha_v = 1 - e^{-2\pi f_v T}

(DERIVATION.md section 13).  The cost at an operator frequency ``f_op`` is
the port's magnitude with the element over the one without,
``|Y(f_op)| / |Y_0(f_op)|`` (from :func:`analysis.passivity.port_response`;
equal to ``|beta / (1 - (1 - beta) e^{-j w T})|``, tested), and the force
factor ``|Y_0| / |Y|``: how much more force moves the tool at the same
velocity amplitude.  Over an operator band (``operator_band_hz``) the cost
is the worst (smallest) ratio on a log grid of the band.  For a virtual
mass also the force ``m_v a`` (N, or N m on the cone) to reach the
acceleration ``a`` (m/s^2, rad/s^2), beyond the damper's.

On the cone the velocity loop is a base-frame lag that turns with the tool;
its component along ``D`` is not derived (:func:`analysis.passivity.hand_port`
refuses it), so there the cost is taken on the error-direction port at
``k_d = 0`` (the pure admittance ``c c_tau`` through the 2-D turning lag),
and ``cost_direction`` says so.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field

import numpy as np

__all__ = ["ControllerDesign", "recommend_controller", "lag_magnitude"]

#: Relative accuracy of the located feasibility boundary (on the variable).
_VAR_RTOL = 1e-4

#: The design variables.
_VARIABLES = ("force_filter_hz", "virtual_mass", "velocity_bandwidth_hz")

#: Frequencies of an operator band (log grid, ends included).
_BAND_POINTS = 21

#: Largest number of grid values.
MAX_VALUES = 41


def lag_magnitude(beta, omega, T):
    r"""``|beta / (1 - (1 - beta) e^{-j omega T})|``: the ZOH lag's gain.

    Parameters
    ----------
    beta : float
        Lag coefficient in (0, 1] (``1`` = no lag).
    omega : float
        Frequency (rad/s).
    T : float
        Tick (s).

    Returns
    -------
    float
        Magnitude (1 at ``omega = 0``).

    Examples
    --------
    >>> round(lag_magnitude(1.0, 10.0, 1 / 300), 12)
    1.0
    """
    return float(abs(beta / (1.0 - (1.0 - beta) * np.exp(-1j * omega * T))))


@dataclass(frozen=True)
class ControllerDesign:
    """Result of :func:`recommend_controller`.

    Attributes
    ----------
    task, user : str
    variable : str
        ``"force_filter_hz"`` (Hz), ``"virtual_mass"`` (kg; kg m^2 cone) or
        ``"velocity_bandwidth_hz"`` (Hz).
    values : tuple of float
        Grid of the variable.
    feasible : tuple of bool
        Whether the gain-margin requirement can be met at each value.
    kd_pieces : tuple of tuple
        At each value, the ``k_d`` intervals meeting the gain margin at
        every grid force.
    boundaries : tuple of float
        Located feasibility boundaries of the variable (rel. ``_VAR_RTOL``).
    operator_frequency_hz : float
        Frequency of the transparency cost (Hz); with a band, its lower end.
    admittance_ratio : tuple of float
        ``|Y(f_op)| / |Y_0(f_op)|`` along ``D`` at each value (over a band:
        its smallest value on the band's grid).
    force_factor : tuple of float
        ``1 / admittance_ratio``: force needed for the same velocity.
    inertial_force : tuple of float or None
        ``m_v a`` at ``acceleration`` (virtual mass only).
    acceleration : float or None
    recommended : float or None
        Feasible grid value with the smallest transparency cost.
    design : analysis.design.KdDesign or None
        :func:`analysis.design.recommend_kd` at ``recommended`` (None when
        not run or nothing is feasible).
    requirements : dict
    certified : bool
        True when every stable ``k_d`` set behind ``feasible`` is certified
        (:attr:`analysis.StableSet.certified`); False otherwise (e.g. an
        operator box sampled by :mod:`analysis.robust`): the feasibility
        is then NOT a guarantee, and the table and note say so.
    note : str
        What the result rests on (read it: the feasibility of the table is
        the gain-margin requirement only).
    operator_band_hz : (float, float) or None
        The band of the cost, or None (one frequency).
    cost_frequency_hz : tuple of float
        Frequency (Hz) of the worst ratio at each value.
    cost_direction : str
        ``"preferred"`` (along ``D``) or ``"normal, k_d = 0"`` (cone with
        the velocity loop; module docstring).
    """

    task: str
    user: str
    variable: str
    values: tuple
    feasible: tuple
    kd_pieces: tuple
    boundaries: tuple
    operator_frequency_hz: float
    admittance_ratio: tuple
    force_factor: tuple
    inertial_force: tuple | None
    acceleration: float | None
    recommended: float | None
    design: object = field(default=None, repr=False)
    requirements: dict = field(default_factory=dict)
    note: str = ""
    certified: bool = True
    operator_band_hz: tuple | None = None
    cost_frequency_hz: tuple = ()
    cost_direction: str = "preferred"

    def to_dict(self):
        """JSON-ready dict: the table's columns, the requirements, the
        recommended value and its ``recommend_kd`` design (``k_d``, margins)."""
        d = self.design
        design = None
        if d is not None:
            design = {k: getattr(d, k) for k in (
                "k_d", "feasible", "binding", "spectral_radius",
                "convergence_time_s", "gain_margin", "lower_gain_margin",
                "phase_margin_deg", "delay_margin_s") if hasattr(d, k)}
        return dict(
            task=self.task, user=self.user, variable=self.variable,
            unit=_unit(self.variable, self.task), values=list(self.values),
            feasible=list(self.feasible),
            kd_pieces=[[list(p) for p in pcs] for pcs in self.kd_pieces],
            boundaries=list(self.boundaries),
            operator_frequency_hz=self.operator_frequency_hz,
            operator_band_hz=None if self.operator_band_hz is None else list(
                self.operator_band_hz),
            cost_frequency_hz=list(self.cost_frequency_hz),
            cost_direction=self.cost_direction,
            admittance_ratio=list(self.admittance_ratio),
            force_factor=list(self.force_factor),
            inertial_force=None if self.inertial_force is None else list(
                self.inertial_force),
            acceleration=self.acceleration, recommended=self.recommended,
            design=design, requirements=dict(self.requirements),
            certified=self.certified, note=self.note)

    def table(self):
        """The trade-off as text, one row per grid value."""
        unit = _unit(self.variable, self.task)
        at = (f"{self.operator_band_hz[0]:g}-{self.operator_band_hz[1]:g} Hz (worst)"
              if self.operator_band_hz else f"{self.operator_frequency_hz:g} Hz")
        head = (f"{self.variable} ({unit}) | feasible | k_d meeting GM | "
                f"|Y|/|Y0| at {at} | force x")
        if self.inertial_force is not None:
            head += f" | m_v a at a = {self.acceleration:g}"
        rows = [head] if self.certified else [
            "NOT proved: some stable k_d set is sampled, not certified "
            "(see .note)", head]
        for i, v in enumerate(self.values):
            pcs = ", ".join(f"({lo:.4g}, {hi:.4g})" for lo, hi in
                            self.kd_pieces[i]) or "none"
            r = (f"{v:.4g} | {'yes' if self.feasible[i] else 'no'} | {pcs} | "
                 f"{self.admittance_ratio[i]:.4f} | {self.force_factor[i]:.4f}")
            if self.inertial_force is not None:
                r += f" | {self.inertial_force[i]:.4g}"
            rows.append(r)
        return "\n".join(rows)


def _unit(variable, task):
    if variable in ("force_filter_hz", "velocity_bandwidth_hz"):
        return "Hz"
    return "kg m^2" if task == "rcm" else "kg"


def _pieces(task, user, kw, forces, gm, proof):
    """``k_d`` intervals meeting the two-sided gain margin at every force.

    :func:`analysis.design._gm_feasible_pieces` (a gain margin is a factor
    on ``g = k_d / (1 - k_d)``) mapped back to ``k_d``; ``proof`` (a list)
    collects the ``certified`` flag of every stable set used (an operator
    box may be a sampled, uncertified set).
    """
    from .design import _gm_feasible_pieces

    pieces = _gm_feasible_pieces(task, user, kw, forces, gm, proof=proof)
    return tuple((a / (1.0 + a), 1.0 if math.isinf(b) else b / (1.0 + b))
                 for a, b in pieces)

def _ok(pieces, k_d):
    if k_d is None:
        return bool(pieces)
    return any(lo < k_d < hi for lo, hi in pieces)


def recommend_controller(task, user, *, force_filter_hz=None,
                         virtual_mass=None, velocity_bandwidth_hz=None,
                         n_values=9, force_range=None,
                         n_forces=3, min_gain_margin=2.0,
                         min_phase_margin_deg=45.0, min_delay_margin_s=None,
                         operator_frequency_hz=2.0, operator_band_hz=None,
                         acceleration=1.0, full_design=True, **params):
    """Controller setting (filter, virtual mass or velocity loop) and ``k_d``.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    force_filter_hz, virtual_mass, velocity_bandwidth_hz : (float, float)
        Exactly one: the range ``(lo, hi)``, ``0 < lo < hi``, of the design
        variable (Hz; kg, kg m^2 on the cone; Hz), scanned on a log grid.
        The other two may be given as fixed values in ``params``.
    n_values : int, optional
        Grid values, in [2, MAX_VALUES].
    force_range : (float, float), optional
        As for :func:`analysis.design.recommend_kd` (default 0.5-2 x the
        paper force).
    n_forces : int, optional
        Grid forces for the feasibility of each setting (ends included).
    min_gain_margin, min_phase_margin_deg, min_delay_margin_s
        The requirements of :func:`analysis.design.recommend_kd`.
    operator_frequency_hz : float, optional
        Frequency of the transparency cost (Hz, > 0; default 2 Hz, a
        voluntary hand motion).
    operator_band_hz : (float, float), optional
        A band ``0 < lo <= hi`` (Hz) instead: the cost is the worst ratio
        over it (``_BAND_POINTS`` log-spaced frequencies).
    acceleration : float, optional
        Acceleration of the inertial force ``m_v a`` (m/s^2, rad/s^2 cone).
    full_design : bool, optional
        Run :func:`analysis.design.recommend_kd` at the recommended setting
        (phase/delay margins, fastest ``k_d``; 10-70 s on the cone).
    **params
        Keywords of :func:`symbolic.closed_loop` (the arm keywords among
        them); ``k_d`` makes feasibility "this ``k_d`` meets the gain
        margin".  An arm keyword given as a range ``(lo, hi)`` (an operator
        box, :mod:`analysis.robust`) makes feasibility "for every operator
        in the box"; ``design`` is then None, and ``certified`` says whether
        the box's sets are proved.

    Returns
    -------
    ControllerDesign

    Raises
    ------
    ValueError
        Bad ranges or values (named).
    TypeError
        Not exactly one design variable, or an unknown keyword.
    """
    from models._checks import check_int

    from .design import _design_keywords, recommend_kd

    given = {k: v for k, v in (("force_filter_hz", force_filter_hz),
                               ("virtual_mass", virtual_mass),
                               ("velocity_bandwidth_hz", velocity_bandwidth_hz))
             if v is not None}
    if len(given) != 1:
        raise TypeError("recommend_controller() needs exactly one of "
                        f"force_filter_hz=(lo, hi), virtual_mass=(lo, hi) or "
                        f"velocity_bandwidth_hz=(lo, hi); "
                        f"got {sorted(given) or 'none'}")
    (var, rng), = given.items()
    try:
        lo, hi = (float(v) for v in rng)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{var}={rng!r} must be a pair (lo, hi)") from exc
    if not (0.0 < lo < hi < math.inf):
        raise ValueError(f"{var}=({lo:g}, {hi:g}) must satisfy 0 < lo < hi")
    for name, val in (("operator_frequency_hz", operator_frequency_hz),
                      ("acceleration", acceleration)):
        if isinstance(val, bool) or not isinstance(val, numbers.Real) or \
                not (0.0 < float(val) < math.inf):
            raise ValueError(f"{name}={val!r} is outside (0, inf)")
    band = None
    if operator_band_hz is not None:
        try:
            band = tuple(float(v) for v in operator_band_hz)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"operator_band_hz={operator_band_hz!r} must be a pair "
                             f"(lo, hi) of frequencies (Hz)") from exc
        if len(band) != 2 or not (0.0 < band[0] <= band[1] < math.inf):
            raise ValueError(f"operator_band_hz={operator_band_hz!r} must satisfy "
                             f"0 < lo <= hi (Hz)")
    n_values = check_int(n_values, "n_values", 2, MAX_VALUES)
    n_forces = check_int(n_forces, "n_forces", 1, 200)
    if isinstance(min_gain_margin, bool) or \
            not isinstance(min_gain_margin, numbers.Real) or \
            not (1.0 <= float(min_gain_margin) < math.inf):
        raise ValueError(
            f"min_gain_margin={min_gain_margin!r} is outside [1, inf)")
    k_d = params.pop("k_d", None)
    if k_d is not None and not (0.0 <= float(k_d) < 1.0):
        raise ValueError(f"k_d={k_d!r} is outside [0, 1)")
    kw = _design_keywords(task, user, params, "recommend_controller")
    if force_range is None:
        F0 = float(kw["force"])
        force_range = (0.5 * F0, 2.0 * F0)
    F1, F2 = (float(v) for v in force_range)
    if not (0.0 < F1 <= F2 < math.inf):
        raise ValueError(
            f"force_range=({F1:g}, {F2:g}) must satisfy 0 < F_min <= F_max")
    forces = np.unique(np.linspace(F1, F2, int(n_forces)))
    gm = float(min_gain_margin)
    values = np.geomspace(lo, hi, int(n_values))

    from .robust import is_box

    box = is_box(kw)
    proof = []

    def pieces_at(v):
        return _pieces(task, user, dict(kw, **{var: float(v)}), forces, gm,
                       proof)

    pcs = [pieces_at(v) for v in values]
    ok = [_ok(p, k_d) for p in pcs]
    bounds = []
    for i in range(values.size - 1):
        if ok[i] == ok[i + 1]:
            continue
        a, b = math.log(values[i]), math.log(values[i + 1])
        fa = ok[i]
        while b - a > _VAR_RTOL:
            m = 0.5 * (a + b)
            if _ok(pieces_at(math.exp(m)), k_d) == fa:
                a = m
            else:
                b = m
        bounds.append(math.exp(0.5 * (a + b)))
    # transparency cost along D (the hand port, preferred direction)
    from .passivity import hand_port, port_response

    if band is None:
        freqs = np.array([float(operator_frequency_hz)])
    else:
        freqs = np.geomspace(band[0], band[1], _BAND_POINTS if band[1] > band[0] else 1)
    w = 2.0 * math.pi * freqs
    # the port does not depend on the operator (hand_port: the arm is the
    # termination), so a box's ranges are left out of it
    port_kw = {k: v for k, v in kw.items()
               if not isinstance(v, (tuple, list))}
    port_kw["k_d"] = kw["k_d"] if k_d is None else float(k_d)
    direction = "preferred"
    if task == "rcm" and (var == "velocity_bandwidth_hz"
                          or port_kw.get("velocity_bandwidth_hz") is not None):
        # the turning lag's D-component is not derived: the error direction
        # at k_d = 0 (the pure admittance through the 2-D lag)
        direction = "normal"
        port_kw["k_d"] = 0.0

    def mag(**extra):
        p = hand_port(task, user, direction=direction, **dict(port_kw, **extra))
        return np.abs(np.ravel(port_response(p, w)))

    y0 = mag()  # without the element (kw holds its default)
    ratio, at = [], []
    for v in values:
        rr = mag(**{var: float(v)}) / y0
        i = int(np.argmin(rr))
        ratio.append(float(rr[i]))
        at.append(float(freqs[i]))
    factor = [1.0 / r for r in ratio]
    inertial = (tuple(float(v) * float(acceleration) for v in values)
                if var == "virtual_mass" else None)
    feas_idx = [i for i in range(values.size) if ok[i]]
    rec = None
    if feas_idx:
        rec = float(values[min(feas_idx, key=lambda i: factor[i])])
    design = None
    certified = bool(proof) and all(proof)
    if full_design and rec is not None and not box:
        dkw = dict(params, **{var: rec})
        if k_d is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                design = recommend_kd(
                    task, user, force_range=(F1, F2),
                    min_gain_margin=gm,
                    min_phase_margin_deg=min_phase_margin_deg,
                    min_delay_margin_s=min_delay_margin_s,
                    n_forces=max(int(n_forces), 2), **dkw)
    req = dict(min_gain_margin=gm, min_phase_margin_deg=min_phase_margin_deg,
               min_delay_margin_s=min_delay_margin_s)
    note = (f"feasible = some k_d (or the given k_d) is stable with gain "
            f"margin >= {gm:g} at the {forces.size} grid forces in "
            f"[{F1:g}, {F2:g}] (analysis.stable_kd_intervals); phase/delay margins "
            f"only in .design (recommend_kd at the recommended value)"
            + ("" if certified else "; some stable set is NOT proved "
               "(sampled): feasibility is not a guarantee")
            + (f"; operator box {', '.join(f'{k}={v}' for k, v in kw.items() if isinstance(v, (tuple, list)))}"
               f": k_d sets stable for every operator in the box"
               "; no recommend_kd over a box (design=None)"
               if box else "; the arm is one operator (a point)")
            + "; the cost is the "
            + ("preferred-direction hand port" if direction == "preferred" else
               "error-direction hand port at k_d = 0 (cone, velocity loop: the "
               "turning lag's D-component is not derived)")
            + (f" at {float(operator_frequency_hz):g} Hz" if band is None else
               f", worst over {band[0]:g}-{band[1]:g} Hz"))
    return ControllerDesign(
        task=task, user=user, variable=var, values=tuple(map(float, values)),
        feasible=tuple(ok), kd_pieces=tuple(pcs), boundaries=tuple(bounds),
        operator_frequency_hz=float(operator_frequency_hz),
        admittance_ratio=tuple(ratio), force_factor=tuple(factor),
        inertial_force=inertial,
        acceleration=float(acceleration) if inertial is not None else None,
        recommended=rec, design=design, requirements=req, note=note,
        certified=certified, operator_band_hz=band, cost_frequency_hz=tuple(at),
        cost_direction=("preferred" if direction == "preferred" else
                        "normal, k_d = 0"))
