"""The fixture's plant over a parameter box, certified.

:func:`plant_polytope` (the plant matrices of a box of
:data:`BOX_PARAMETERS` as a :class:`~analysis.lmi.BernsteinPolytope`) and
:func:`certify_box` (a Lyapunov certificate for arbitrary variation at every
tick or every frame, :data:`TIME_VARIATIONS`), returning a
:class:`RobustCertificate`.
"""

from __future__ import annotations

import itertools

import math
from dataclasses import dataclass

import numpy as np

from .bernstein import BernsteinPolytope, bernstein_polytope
from .check import LyapunovCertificate
from .sdp import FORMULATIONS, common_lyapunov, poly_lyapunov

__all__ = ["BOX_PARAMETERS", "RobustCertificate", "plant_polytope", "TIME_VARIATIONS",
           "certify_box"]


#: Continuous plant keywords that may vary in a box.
BOX_PARAMETERS = ("force", "c_tau", "human_gain", "c", "error_scale")


@dataclass(frozen=True)
class RobustCertificate:
    """Robust stability certificate of the fixture loop over a box.

    Attributes
    ----------
    status : {"certified", "infeasible", "unverified"}
        Status of :attr:`certificate` (only ``"certified"`` means stable).
    task, user : str
        The model.
    k_d : float
        Closed-loop gain of eq. (11).
    certificate : LyapunovCertificate
        The SDP result on the polytope's vertices, in the balanced
        coordinates of :attr:`polytope` (``x_b = D^-1 x``); :attr:`P` is the
        certificate in the plant's own coordinates.
    polytope : BernsteinPolytope or analysis.tickwise.TickFamily
        Vertices of the balanced family (lifted, or per tick phase), box,
        scaling.
    time_variation : {"tick-wise", "frame-wise"}
        ``"tick-wise"``: the parameters may change at every servo tick;
        ``"frame-wise"`` (lifted model, ``N > 1``): constant within a sensor
        frame, arbitrary from frame to frame.
    dt : float
        Sampling time of the certified model (s).
    assumption : str
        What the claim assumes beyond the box and the linearisation
        (``"none"`` when nothing): the frame-wise constancy, and on the cone
        how the force's history enters the rotation factor.
    """

    status: str
    task: str
    user: str
    k_d: float
    certificate: LyapunovCertificate
    polytope: object
    time_variation: str
    dt: float
    assumption: str = "none"
    note: str = ""

    @property
    def certified(self):
        """True only for a verified certificate."""
        return self.status == "certified"

    @property
    def P(self):
        """Lyapunov matrix (or matrices) in the plant's coordinates.

        ``P = D^-1 Pb D^-1`` from the balanced certificate ``Pb``; None
        without a point.  For a tick-wise certificate a dict: phase (or
        ``(phase, vertex)``) to the matrix of that phase's state.
        """
        Pb = self.certificate.P
        if Pb is None:
            return None
        if isinstance(Pb, dict):
            scs = getattr(self.polytope, "scalings", ())
            out = {}
            for key, M in Pb.items():
                i = key if isinstance(key, (int, np.integer)) else key[0]
                sc = scs[i] if scs else np.ones(M.shape[0])
                out[key] = M / (sc[:, None] * sc[None, :])
            return out
        sc = self.polytope.scaling
        if sc is None:
            return Pb
        return Pb / (sc[:, None] * sc[None, :])

    @property
    def proof(self):
        """``"lmi"`` when a certified claim is proved for the vertex matrices
        (the polytope contains the family: multi-affine, polynomial, or the
        tick model's exact ranges), ``"numerical enclosure"`` when the family
        is not polynomial and its Bernstein form's remainder is estimated
        from samples (:attr:`BernsteinPolytope.remainder`: the cone's force
        or ``c`` frame-wise), None when not certified."""
        if not self.certified:
            return None
        return "lmi" if getattr(self.polytope, "polynomial", True) else "numerical enclosure"

    @property
    def claim(self):
        """One sentence stating what was (or would be) certified."""
        box = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in zip(
            self.polytope.names, self.polytope.lower, self.polytope.upper))
        when = ("changing arbitrarily every servo tick"
                if self.time_variation == "tick-wise" else
                "constant within each sensor frame and changing arbitrarily "
                "from frame to frame")
        hull = "" if self.polytope.exact else (
            " (over-bounded: conservative)"
            if self.polytope.polynomial else
            f" (Bernstein approximation plus a sampled remainder bound "
            f"{self.polytope.remainder:.2g}: numerical enclosure)")
        history = getattr(self.polytope, "history", "")
        extra = f"; {history}" if history else ""
        assume = "" if self.assumption == "none" else \
            f"; ASSUMES {self.assumption}"
        why = f"; {self.note}" if self.note else ""
        return (f"linearised {self.task}/{self.user} loop with k_d = "
                f"{self.k_d:g} asymptotically stable for "
                f"{box or 'fixed parameters'} "
                f"{when}{hull}{extra}{assume}{why}")


def _design_keywords(task, user, params):
    """The canonical keywords: ``paper_design`` defaults updated by params."""
    from models.params import paper_design

    if "k_d" in params:
        raise TypeError("k_d is not a keyword here (it is an argument or "
                        "the bisected variable)")
    if "kind" in params:
        raise TypeError("kind is not a keyword here (the closed loop is used)")
    from models.params import CONTROLLER_KEYWORDS

    kw = paper_design(task, user)
    del kw["k_d"]
    unknown = sorted(set(params) - set(kw) - {"sensor_period"}
                     - set(CONTROLLER_KEYWORDS))
    if unknown:
        raise TypeError(
            f"unexpected keyword argument(s) {unknown}; allowed: "
            f"{sorted(kw) + list(CONTROLLER_KEYWORDS)}"
        )
    kw.update(params)
    return kw


def _require_box(box):
    """A ValueError for an empty box (nothing varies: nothing to certify)."""
    if not box:
        raise ValueError(
            f"box={{}} is empty: give at least one parameter range, name -> "
            f"(lo, hi), name one of {BOX_PARAMETERS} (for a fixed plant use "
            f"common_lyapunov on its matrix, or analysis.stable_kd_intervals)"
        )


def _check_box(box, params):
    """Validated box: dict name -> (lo, hi) of floats (may be empty: the
    public entry points call :func:`_require_box`)."""
    from models._checks import check_range

    if not isinstance(box, dict):
        raise ValueError(f"box={box!r} must be a dict name -> (lo, hi)")
    out = {}
    for name, rng in box.items():
        if name not in BOX_PARAMETERS:
            raise ValueError(
                f"box parameter {name!r} is not one of {BOX_PARAMETERS}"
            )
        if name in params:
            raise TypeError(
                f"{name} is given both as a keyword and in box; give one"
            )
        bad_pair = ValueError(f"box[{name!r}]={rng!r} must be a pair (lo, hi) of reals")
        if isinstance(rng, (str, bytes)) or not hasattr(rng, "__len__") or len(rng) != 2:
            raise bad_pair
        try:
            lo, hi = (float(check_range(v, f"box[{name!r}]", None, None, lo_open=True,
                                        hi_open=True)) for v in rng)
        except ValueError as exc:
            raise bad_pair from exc
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise ValueError(
                f"box[{name!r}]=({lo:g}, {hi:g}) must be finite with lo <= hi"
            )
        out[name] = (lo, hi)
    return out


def plant_polytope(task, user, *, k_d, box, rtol=1e-8, balance=False,
                   **params):
    """Vertices of a polytope containing the plant over a parameter box.

    The closed-loop state matrix of :func:`symbolic.plant_arrays` is
    evaluated over the box and bounded by :func:`bernstein_polytope`; its
    degree in each box parameter is found numerically (at most ``N + 3``
    tried, ``N`` the ticks per sensor frame; a polynomial plant has degree
    at most ``N``).

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    k_d : float
        Closed-loop gain of eq. (11), in [0, 1).
    box : dict
        ``name -> (lo, hi)`` for names in :data:`BOX_PARAMETERS` (SI units
        of the plant keywords: ``force`` N or N m, ``human_gain`` N/m or
        N m/rad, ``c_tau`` in [0, 1], ...).
    rtol : float, optional
        Relative tolerance of the polynomial fits.
    balance : bool, optional
        Bound the balanced family ``D^-1 A D`` instead, ``D`` the diagonal
        power-of-two scaling of :func:`scipy.linalg.matrix_balance` of
        ``|A|`` at the box centre (an exact similarity in floating point;
        the Lyapunov LMIs are invariant under it, ``P = D^-1 Pb D^-1``, and
        it shrinks ``||A||``, which the remainder's margin scales with).
    **params
        Other keywords of :func:`symbolic.plant_arrays` (without ``k_d``);
        unspecified ones default to :func:`models.params.paper_design`.

    Returns
    -------
    BernsteinPolytope

    Raises
    ------
    ValueError
        For a bad box or plant keyword value.
    TypeError
        For unknown keywords, or a parameter given both ways.

    Examples
    --------
    The force enters the path's loop gain linearly (lifted model, three
    states): two vertices, exact.

    >>> poly = plant_polytope("path", "perfect", k_d=0.05,
    ...                       box={"force": (1.0, 4.0)})
    >>> poly.degrees, poly.exact, poly.vertices.shape
    ((1,), True, (2, 3, 3))
    """
    box = _check_box(box, params)
    kw = _design_keywords(task, user, params)
    _require_box(box)
    for name in box:
        kw.pop(name, None)
    from symbolic import plant_arrays

    names = tuple(box)
    base = plant_arrays(task, user, kind="closed", k_d=k_d, **kw,
                        **{n: 0.5 * (box[n][0] + box[n][1]) for n in names})
    n_ticks = base.structure["sensor_ticks"]
    sc = None
    if balance:
        from scipy.linalg import matrix_balance

        _, (sc, _) = matrix_balance(np.abs(base.A), permute=False,
                                    separate=True)
        sc = np.clip(np.asarray(sc, dtype=float), 2.0 ** -30, 2.0 ** 30)

    def fun(theta):
        theta = np.asarray(theta, dtype=float)
        A = plant_arrays(task, user, kind="closed", k_d=k_d, **kw,
                         **{n: theta[:, j] for j, n in enumerate(names)}).A
        A = np.broadcast_to(A, (theta.shape[0],) + A.shape[-2:])
        return A if sc is None else A * sc[None, None, :] / sc[None, :, None]

    poly = bernstein_polytope(
        fun, names, [box[n][0] for n in names], [box[n][1] for n in names],
        max_degree=n_ticks + 3, rtol=rtol,
    )
    from symbolic.plants import _moving_frame

    if poly.polynomial and _moving_frame(task, user) and any(
            n in ("force", "c") and box[n][1] > box[n][0] for n in names):
        # the rotation factors are not polynomial in c F (audit10): on a narrow
        # box the sampled fit reaches the rounding level (cone, force (0.2,
        # 0.200001): fit 1.2e-14, taken for an exact multi-affine family with
        # no remainder); the form is an approximation, its sampled error the
        # remainder, and the claim says so
        from .bernstein import _REMAINDER_FACTOR

        poly = BernsteinPolytope(**{**poly.__dict__, "polynomial": False, "exact": False,
                                    "remainder": _REMAINDER_FACTOR * poly.fit_error})
    return poly if sc is None else BernsteinPolytope(
        **{**poly.__dict__, "scaling": sc})


#: ``time_variation`` values of :func:`certify_box` and :func:`certified_kd_max`.
TIME_VARIATIONS = ("tick", "frame")


def _check_time_variation(time_variation):
    if time_variation not in TIME_VARIATIONS:
        raise ValueError(f"time_variation={time_variation!r} is not one of "
                         f"{TIME_VARIATIONS}")
    return time_variation


def _frame_assumption(task, user, kw):
    """The assumptions of the lifted (frame-wise) model, as one phrase."""
    from symbolic.plants import _moving_frame

    variation, dt = _time_variation_dt(task, user, kw)
    parts = []
    if variation == "frame-wise":
        parts.append("the parameters constant within each sensor frame (the "
                     "force is sampled every servo tick: tick-wise variation "
                     "is not covered)")
    if _moving_frame(task, user):
        parts.append("the force constant from each sample to the application "
                     "of its command (the rotation factor uses the current "
                     "force; a varying force's history is not covered)")
    return " and ".join(parts) if parts else "none"


def _time_variation_dt(task, user, kw):
    from symbolic import structure_of

    st = structure_of(servo_period=kw["servo_period"],
                      servo_delay=kw.get("servo_delay", 0.0),
                      sensor_period=kw.get("sensor_period"),
                      sensor_latency=kw.get("sensor_latency", 0.0),
                      human_delay=kw.get("human_delay", 0.0))
    if st.sensor_ticks == 1:
        return "tick-wise", float(kw["servo_period"])
    return "frame-wise", float(kw["sensor_period"])


def _solver_for(formulation):
    if formulation not in FORMULATIONS:
        raise ValueError(
            f"formulation={formulation!r} is not one of {FORMULATIONS}"
        )
    return common_lyapunov if formulation == "common" else poly_lyapunov


def certify_box(task, user, *, k_d, box, formulation="common",
                solver="CLARABEL", margin=1e-7, time_variation="tick", **params):
    """Certify the fixture loop over a box of time-varying parameters.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    k_d : float
        Closed-loop gain of eq. (11), in [0, 1).
    box : dict
        ``name -> (lo, hi)``, see :func:`plant_polytope`.
    formulation : {"common", "poly"}, optional
        Common quadratic (:func:`common_lyapunov`) or poly-quadratic
        (:func:`poly_lyapunov`) Lyapunov function (periodic ones for
        ``time_variation="tick"``, :func:`analysis.tickwise.periodic_lyapunov`).
    solver, margin
        As for :func:`common_lyapunov`.
    time_variation : {"tick", "frame"}, optional
        ``"tick"`` (default): the parameters may change at every servo tick,
        the cone's rotation factor over every force history
        (:mod:`analysis.tickwise`; ``N`` times the SDP variables of the
        lifted model, see its "Cost" section: too slow for the 47-state
        operator delay line).  ``"frame"``: the lifted model, which
        assumes them constant within each sensor frame and (cone) the force
        constant from sample to application; the result's ``assumption``
        and ``claim`` say so.
    **params
        Other plant keywords (default :func:`models.params.paper_design`).

    Returns
    -------
    RobustCertificate
        ``.claim`` states what a ``"certified"`` status means,
        ``.assumption`` what it assumes.

    Raises
    ------
    ValueError, TypeError
        As for :func:`plant_polytope`; ValueError for an unknown
        formulation or time variation.

    Examples
    --------
    >>> r = certify_box("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)})
    >>> r.status, r.time_variation, r.assumption
    ('certified', 'tick-wise', 'none')
    >>> f = certify_box("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)},
    ...                 time_variation="frame")
    >>> f.time_variation, f.assumption.startswith("the parameters constant")
    ('frame-wise', True)
    """
    solve = _solver_for(formulation)
    _check_time_variation(time_variation)
    kw = _design_keywords(task, user, params)
    _check_box(box, params)
    _require_box(box)
    if time_variation == "tick":
        from ..tickwise import periodic_lyapunov, tick_family

        fam = tick_family(task, user, k_d=k_d, box=box, **params)
        cert = periodic_lyapunov(fam.phases, formulation=formulation,
                                 solver=solver, margin=margin)
        note = _rotation_note(task, user, box, kw, np.shape(fam.phases[0])[-1])
        return RobustCertificate(
            status=_status(cert.status, note), task=task, user=user, k_d=float(k_d),
            certificate=cert, polytope=fam, time_variation="tick-wise",
            dt=fam.dt, assumption="none", note=note)
    poly = plant_polytope(task, user, k_d=k_d, box=box, balance=True,
                          **params)
    cert = solve(poly.vertices, solver=solver, margin=margin,
                 perturbation=poly.remainder)
    note = _rotation_note(task, user, box, kw, np.shape(poly.vertices)[-1])
    for name in box:
        kw.pop(name, None)
    variation, dt = _time_variation_dt(task, user, kw)
    return RobustCertificate(
        status=_status(cert.status, note), task=task, user=user, k_d=float(k_d),
        certificate=cert, polytope=poly, time_variation=variation, dt=dt,
        assumption=_frame_assumption(task, user, kw), note=note,
    )


def _status(status, note):
    """``"unverified"`` for a certificate the rotation check refuses."""
    return "unverified" if note and status == "certified" else status


def _rotation_note(task, user, box, kw, n):
    """Why a certificate on the cone is refused, or ``""`` (audit7).

    The vertex matrices (the lifted model's, and the tick model's ranges of
    ``q = sin(Delta + alpha) - sin(Delta)``) carry the rotation factors as
    computed; a fast turn per tick puts a factor near zero, where its
    relative rounding (:func:`symbolic.plant_inputs._rotation_rel`) has no
    bound and its sign can be wrong.  A relative error ``r`` of the
    factors perturbs a vertex matrix by about ``r ||A||``, and the
    Lyapunov difference by ``2 r ||A||^2 ||P||``: it is covered by half of
    :func:`check_lyapunov`'s allowance ``64 n eps (||A||^2 ||P|| + ||P||)``
    when ``r <= 16 n eps`` (the paper's cone: ``r = 2.2e-15``, under the
    ``3.6e-15`` of ``n = 1``).  Checked at every corner of the box (a force
    box's interior is evaluated only by the remainder's samples or the tick
    model's closed-form ranges).  A fixture with a moving frame (the cone
    fixture, a circle) takes the same check on its quadrature factors'
    estimate (``_rotation_rel(..., fixtures=True)``, not a bound; audit11).
    """
    from models.fixtures.registry import as_task

    fx = as_task(task)
    # a fixture with a moving frame (the cone fixture, a circle): the same
    # guard on its quadrature factors' ESTIMATE (audit11; audit9 'noticed')
    fixture = not isinstance(fx, str)
    if not (fixture or fx == "rcm"):
        return ""
    if fixture and getattr(fx, "sigma_rate", None) is None and getattr(fx, "m", 1) == 1:
        return ""
    from symbolic.plant_inputs import _rotation_rel

    names = tuple(box)
    rel = 0.0
    for corner in itertools.product(*(box[k] for k in names)):
        at = {**kw, **dict(zip(names, (float(v) for v in corner))), "k_d": 0.0}
        rel = max(rel, _rotation_rel(task, user, at, fixtures=fixture))
    lim = 16.0 * max(int(n), 1) * np.finfo(float).eps
    if rel <= lim:
        return ""
    at = {**kw, **{k: box[k][1] for k in names}}
    turn = float(at["c"]) * float(at["force"]) * float(at["servo_period"])
    if fixture:
        turn *= float(getattr(fx, "sigma_rate", None) or 1.0)
    who = (f"the rotation factors of fixture {fx.name!r} are rounded to a relative "
           f"{rel:.2g} (an estimate for a fixture)" if fixture else
           f"the cone's rotation factors are rounded to a relative {rel:.2g}")
    return (f"NOT certified: {who} at a corner of the box (a large turn per tick, c F T "
            f"{'sigma_rate ' if fixture else ''}up to {turn:.4g} rad), above 16 n eps = "
            f"{lim:.2g} (n = {int(n)}: half the numpy check's allowance): the vertex "
            f"matrices are those of the factors as computed")
