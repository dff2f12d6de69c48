r"""Stable ``k_d`` sets for every operator in an impedance box.

A fixture designer's question is not "is it stable for this one arm" but "is
it stable for every person who may hold it" (issue 13).  The operator is
given as a box of its parameters: the arm impedance ``arm_mass`` (kg),
``arm_damping`` (N s/m), ``arm_stiffness`` (N/m) and the corrective
``human_gain`` (N/m; N m/rad on the cone), each a number or a range
``(lo, hi)``, and ``human_delay`` (s) as a range of whole servo ticks, which
are enumerated exactly.  :func:`robust_stable_kd` returns the ``k_d`` set
stable for EVERY operator in the box, with the operator that sets each
boundary (:attr:`analysis.stability.StableSet.worst`).

Method where it provably applies: the Edge Theorem
---------------------------------------------------
At the tick rate (``sensor_period == servo_period``, ``N = 1``) the fixture
gain, the arm terms and the human gain all sit in the one velocity row of
the tick model, so the closed-loop matrix is jointly affine and of rank one,

.. math::

    A(g, \theta) = A_r + u\,\bigl(g\, v_g + \textstyle\sum_i \theta_i v_i\bigr)',
    \qquad g = k_d / (1 - k_d),

and ``det(zI - A) = det(zI - A_r) (1 - g Q_g(z) - sum_i theta_i Q_i(z))``,
``Q_x = v_x'(zI - A_r)^{-1} u``.  This structure is *checked* on the plant
for every call (slopes equal at every vertex, no cross terms, a quarter
point on every axis, one common column ``u``; relative 1e-8), never
assumed.  For a fixed ``g`` the box maps to a polytope of monic polynomials
of one degree, which is Schur stable iff its edges are (Bartlett, Hollot
and Huang, "Root locations of an entire polytope of polynomials: it
suffices to check the edges", Math. Control Signals Systems 1, 1988).  Each
box edge ``theta_a + lambda (theta_b - theta_a)`` gives, per frequency,
two real linear equations in ``(g, lambda)`` (real and imaginary part of
``1 - g Q_g - c_a - lambda Q_e = 0``): closed-form crossing curves
``(g(w), lambda(w))``, evaluated on a frequency grid with the extrema of
``g`` refined (golden section), and the real crossings ``z = +-1`` exactly
(affine in ``lambda`` between the vertices' values).  The candidate pieces
are the reference vertex's stable set minus every curve point with
``0 <= lambda <= 1``.

Certificate.  In the ``(g, lambda)`` plane of one edge the set where a root
is on the unit circle is made of lines (``z = +-1``, and frequencies where
the two equations are dependent) and of curves that end on those lines or
at infinity; so if it meets a rectangle ``[g_1, g_2] x [0, 1]`` it meets the
rectangle's boundary.  The sides ``lambda = 0, 1`` are the vertices, whose
crossings are exact (D-decomposition, :func:`analysis._common._circle_crossings`);
the sides ``g = g_1, g_2`` are checked exactly by a one-parameter
D-decomposition in ``lambda`` at that fixed gain.  So every reported piece
is *proved*: its ends (moved in by the tolerance) pass the exact test on
every edge, no vertex crosses inside it, and the reference vertex is
stable there.  A boundary at a vertex crossing is exact (the vertex's
D-decomposition); a boundary at a fold of an edge curve (not at a vertex)
is the curve's extremum (golden section in the frequency on the closed
form) with its operator on the edge, or, where the exact end test rejected
the candidate piece, the result of bisection with the exact test (within
the tolerance; the operator is the exact test's crossing).  Every interior
end is re-checked one tolerance outside by the exact test; where that
passes (a fold found too low on the grid) the end is moved out by bisection
with the exact test, proved by the same rectangle argument.  The gaps
between pieces come from the frequency grid: a stable window inside an
unstable gap narrower than the grid's detail can be missed (only ever a
loss, never a false "stable").

A human-delay range
-------------------
``human_delay`` as a range is a finite set of whole servo ticks, each value
its own loop (its own polynomial, of its own degree), enumerated exactly.
With more than one delay the pieces are those of the intersection of every
delay's vertex point sets, each certified by the branch and bound below
with every delay's family in turn (:func:`analysis.robust_bnb.lifted_delays`;
on the tick-rate loop too: the branch and bound's family is then affine in
the operator and most delays need one cell), so only the delays near the
binding end need fine cells.

Where it does not apply: the lifted loop
-----------------------------------------
With the camera (``N > 1`` ticks per frame, the paper's path) the lifted
characteristic polynomial is a product over the frame's ticks
(:func:`symbolic.plants._lifted_coefficients`): polynomial of degree up to
``N`` in the arm parameters, so no edge result holds.  Then the pieces are
proved by branch and bound (:mod:`analysis.robust_bnb`, method ``"branch
and bound"``): zero exclusion on the unit circle over sub-boxes of the
operator, with the characteristic polynomial enclosed exactly in the
operator (Chebyshev interpolation of degree ``N``, checked against the
closed form) and counterexamples (the worst operators, interior ones
included) cutting the candidate pieces; ``certified=False`` only when a
sub-box stays undecided at the work bound (its sub-boxes in the note).
With the controller's own dynamics (force filter, virtual mass, velocity
loop; at the tick rate too, where the operator and the gain no longer share
one column) the coefficients come from the tick model's determinants
instead (:mod:`analysis.robust_ctrl`: the operator enters the tick matrix
with rank one, checked, so the family has the same degrees; the rounding
of the evaluation bounded, :mod:`analysis.verified_det`, for the tick
matrices as computed, their own construction not covered; and the family
checked against
``characteristic_coefficients(method="det")``).  Where no family passes its
checks (the reason is in the note) the result is the intersection of the
exact stable sets of sampled operators: the NECESSARY side only,
``certified=False``, method ``"sampled operators"``.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._common import (
    _circle_crossings,
    _first_few,
    _kd_from_g,
    _pieces_from_breaks,
    _spectral_radius,
)
from .robust_edge import _edge_method, _edge_structure, _plants, _rank_one  # noqa: F401
from .stability.results import format_end

__all__ = ["BOX_KEYWORDS", "RobustMargins", "is_box", "split_box", "robust_margins",
           "robust_stable_kd"]

#: Keywords that may be ranges ``(lo, hi)``.
BOX_KEYWORDS = ("arm_mass", "arm_damping", "arm_stiffness", "human_gain",
                "human_delay")

#: The continuous axes (``human_delay`` is enumerated).
_AXES = ("arm_mass", "arm_damping", "arm_stiffness", "human_gain")

#: Boundary tolerance in ``k_d`` of the robust set.
_TOL = 1e-8

#: Most delay values a box may enumerate.
_MAX_DELAYS = 64


def is_box(params):
    """True when some keyword of :data:`BOX_KEYWORDS` is a range (tuple or list)."""
    return any(k in BOX_KEYWORDS and isinstance(v, (tuple, list))
               for k, v in params.items())


def split_box(params):
    """Split keywords into fixed values and ranges ``{name: (lo, hi)}``.

    A range with ``lo == hi`` is a fixed value.  Raises ``ValueError`` for a
    range that is not two finite numbers ``0 <= lo <= hi``, ``TypeError`` for
    a range given to a keyword that takes none.
    """
    fixed, box = {}, {}
    for k, v in params.items():
        if isinstance(v, (tuple, list)):
            if k not in BOX_KEYWORDS:
                raise TypeError(f"{k}={v!r}: only {BOX_KEYWORDS} take a range (lo, hi)")
            try:
                if len(v) != 2:
                    raise ValueError
                lo, hi = float(v[0]), float(v[1])
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{k}={v!r} must be a number or a range (lo, hi) "
                                 f"of two numbers") from exc
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise ValueError(f"{k}={v!r}: a range needs 0 <= lo <= hi < inf")
            if lo == hi:
                fixed[k] = lo
            else:
                box[k] = (lo, hi)
        else:
            fixed[k] = v
    return fixed, box


def _warning_class():
    from .stability import StabilityWarning

    return StabilityWarning


def _sampled_method(task, user, design, axes, box, n_grid=3):
    """Intersection of the exact stable sets of sampled operators (NOT certified)."""
    levels = [np.linspace(box[a][0], box[a][1], n_grid) for a in axes]
    ops = [dict(zip(axes, vals)) for vals in itertools.product(*levels)] or [{}]
    A, dt = _plants(task, user, design, ops, np.array([0.0, 0.5]))
    out = None
    n = A.shape[-1]
    U, V = np.empty((len(ops), n)), np.empty((len(ops), n))
    for k in range(len(ops)):
        U[k], V[k], _ = _rank_one(A[k, 1] - A[k, 0])
    idx, _, gam, _ = _circle_crossings(A[:, 0], U, V)
    for k, op in enumerate(ops):
        kd = [float(_kd_from_g(gm)) for i, gm in zip(idx, gam)
              if i == k and np.isfinite(gm) and gm > 0]
        Ak0, uv = A[k, 0], np.outer(U[k], V[k])

        def rho(kds, Ak0=Ak0, uv=uv):
            g = np.asarray(kds) / (1.0 - np.asarray(kds))
            return _spectral_radius(Ak0[None] + g[:, None, None] * uv[None])

        # a closed k_d = 0 only where its radius is clear of 1: the loop's
        # integrator puts a root at z = 1 exactly at k_d = 0 on many designs,
        # which floating-point eigenvalues read either side of 1; the
        # candidate is proved or cut by the certificate either way, but a
        # closed end there can never be proved (audit13)
        pcs = [dict(lo=lo, hi=hi, lo_closed=(lo == 0.0 and rho([0.0])[0] < 1.0 - 1e-9),
                    worst_lo=dict(op) if lo > 0 else None,
                    worst_hi=dict(op) if hi < 1 else None)
               for lo, hi in _pieces_from_breaks([x for x in kd if 0 < x < 1], 0.0, 1.0, rho)]
        out = pcs if out is None else _intersect(out, pcs)
    return out, len(ops), dt


def _worst_operators(pieces):
    """The worst operators of robust pieces (dicts with ends ``lo``, ``hi``
    and operators ``worst_lo``, ``worst_hi``), for
    :attr:`analysis.stability.StableSet.worst`: one ``{"k_d", "end",
    "operator"}`` per end strictly inside (0, 1) that has one, the
    operator's values as floats, in the pieces' order."""
    worst = []
    for p in pieces:
        for end, key in (("lo", "worst_lo"), ("hi", "worst_hi")):
            if p[key] is not None and 0.0 < p[end] < 1.0:
                worst.append({"k_d": p[end], "end": end,
                              "operator": {k: float(v) for k, v in p[key].items()}})
    return worst


def _intersect(P, R):
    """Intersection of two piece lists (dicts with ends and worst operators)."""
    out = []
    for p in P:
        for r in R:
            lo, hi = max(p["lo"], r["lo"]), min(p["hi"], r["hi"])
            if hi <= lo:
                continue
            wl = p["worst_lo"] if p["lo"] >= r["lo"] else r["worst_lo"]
            wh = p["worst_hi"] if p["hi"] <= r["hi"] else r["worst_hi"]
            lc = (p["lo_closed"] or p["lo"] < lo) and (r["lo_closed"] or r["lo"] < lo)
            out.append(dict(lo=lo, hi=hi, lo_closed=lc, worst_lo=wl, worst_hi=wh))
    return out


def _delay_values(design, box):
    T = float(design["servo_period"])
    if "human_delay" not in box:
        return [None]
    lo, hi = box["human_delay"]
    ks = list(range(math.ceil(lo / T - 1e-9), math.floor(hi / T + 1e-9) + 1))
    if not ks:
        raise ValueError(f"human_delay={box['human_delay']!r} holds no whole servo tick "
                         f"({T:g} s)")
    if len(ks) > _MAX_DELAYS:
        raise ValueError(f"human_delay={box['human_delay']!r} holds {len(ks)} whole ticks; "
                         f"at most {_MAX_DELAYS} are enumerated")
    return [k * T for k in ks]


def robust_stable_kd(task, user, *, tol=_TOL, **params):
    """The ``k_d`` set stable for every operator in a box.

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.stable_kd_intervals` (``user="human"`` for a box).
    tol : float, optional
        Boundary tolerance in ``k_d`` (default 1e-8).
    **params
        The keywords of :func:`symbolic.closed_loop` except ``k_d``; those of
        :data:`BOX_KEYWORDS` may be ranges ``(lo, hi)`` (``arm_mass`` kg,
        ``arm_damping`` N s/m, ``arm_stiffness`` N/m, ``human_gain`` N/m,
        ``human_delay`` s, whole servo ticks, enumerated).

    Returns
    -------
    StableSet
        ``.intervals`` the pieces stable for every operator; ``.worst`` per
        piece end a dict ``{"k_d", "end", "operator"}``; ``.box`` the ranges;
        ``.method`` ``"edge theorem"`` (certified, ``N = 1``), ``"branch and
        bound"`` (the lifted loop; certified unless a sub-box stays
        undecided) or ``"sampled operators"`` (``certified=False``, the
        lifted loop with the controller's own dynamics).

    Examples
    --------
    >>> s = robust_stable_kd("path", "human", sensor_period=1/300,
    ...                      sensor_latency=1/300, arm_mass=(0.5, 3.0))
    >>> s.method, s.certified
    ('edge theorem', True)
    """
    from .stability import StableSet, _design

    if not (isinstance(tol, float) and 1e-12 <= tol <= 1e-3):
        raise ValueError(f"tol={tol!r} is outside [1e-12, 1e-3] (a float)")
    fixed, box = split_box(params)
    if not box:  # every range degenerate: the point design
        from .stability import stable_kd_intervals

        return stable_kd_intervals(task, user, **fixed)
    from .coupled import is_coupled

    if is_coupled(task, user):  # an m x m loop (analysis.coupled_box)
        from .coupled_box import coupled_box_kd

        return _coupled_rotation_guard(coupled_box_kd(task, user, params, tol=tol),
                                       task, user, fixed, box)
    if user != "human":
        raise ValueError(f"a range of {tuple(box)} needs user='human' (got {user!r})")
    design = _design(task, user, fixed, func="stable_kd_intervals", exclude=("k_d",))
    axes = tuple(a for a in _AXES if a in box)
    total, certified, methods, dt, notes, bnb_notes = None, True, set(), math.nan, [], []
    edge_unproved = []  # (k_d, rho) the Edge Theorem's matrix certificate left (audit11)
    used = tol  # the tolerance achieved (branch and bound may need more: rounding)
    delays = _delay_values(design, box)
    if len(delays) > 1:
        from . import robust_bnb

        # a delay range: every delay's family certifies the common pieces (on
        # the tick-rate loop too, where the Edge Theorem would run per delay:
        # the cone's literature box x 0.1-0.4 N m/rad x 46 delays, 9.9 s CPU
        # against 81 s, the same end to 4e-15)
        try:
            total, certified, info, dt = robust_bnb.lifted_delays(task, user, design, axes,
                                                                  box, delays, tol)
            used = max(used, info.get("tol", tol))
            methods.add("branch and bound")
            bnb_notes.append(robust_bnb.describe(certified, info, tol)
                             + f"; {info['delays']} delays enumerated, each its own family")
            delays = []
        except robust_bnb.NoFamily:
            total, certified = None, True   # per delay below (sampled where no family)
    for delay in delays:
        dsg = dict(design)
        if delay is not None:
            dsg["human_delay"] = delay
        st = _edge_structure(task, user, dsg, axes, box)
        if st is not None:
            pcs, ok = _edge_method(task, user, dsg, axes, box, st, tol)
            certified &= ok
            edge_unproved += st.get("unproved", [])
            methods.add("edge theorem")
            dt = st["dt"]
        else:
            from . import robust_bnb

            try:  # the lifted loop: certified by branch and bound
                pcs, ok, info, dt = robust_bnb.lifted_method(task, user, dsg, axes, box, tol)
                certified &= ok
                used = max(used, info.get("tol", tol))
                methods.add("branch and bound")
                bnb_notes.append(robust_bnb.describe(ok, info, tol))
            except robust_bnb.NoFamily as exc:
                pcs, nops, dt = _sampled_method(task, user, dsg, axes, box)
                certified = False
                methods.add("sampled operators")
                notes.append(f"{nops} operators; no checked polynomial family: {exc}")
        if delay is not None:
            for p in pcs:
                for key in ("worst_lo", "worst_hi"):
                    if p[key] is not None:
                        p[key] = dict(p[key], human_delay=delay)
        total = pcs if total is None else _intersect(total, pcs)
    method = " + ".join(sorted(methods))
    if "human_delay" in box:
        method += " + enumeration"
    if methods == {"branch and bound"}:
        note = bnb_notes[0] if len(set(bnb_notes)) == 1 else " | ".join(
            f"delay {i + 1}: {t}" for i, t in enumerate(bnb_notes))
    elif certified and "branch and bound" in methods:
        note = ("certified for every operator in the box: Edge Theorem on the tick-rate "
                "delays, branch and bound on the lifted ones")
    elif certified:
        note = (f"certified for every operator in the box: Edge Theorem (Bartlett, Hollot "
                f"and Huang 1988) on the jointly affine tick-rate loop, every piece proved "
                f"by exact one-parameter D-decompositions on every box edge at its ends "
                f"(moved in by {tol:g}); a stable window inside an unstable gap finer than "
                f"the frequency grid can be missed (a loss only)")
    else:
        note = ("NOT certified: no edge result and no branch and bound for this loop; "
                "the pieces are the intersection of the exact "
                f"stable sets of sampled operators ({', '.join(notes) or 'a failed edge test'}): "
                "a necessary condition; the worst operator found destabilises every k_d "
                "outside them, nothing inside is proved for the whole box")
    if edge_unproved:
        shown = _first_few(edge_unproved, lambda t: f"k_d = {t[0]:.17g} (rho {t[1]:.17g})")
        why = (f"NOT certified: the Edge Theorem's vertex verdict at {shown} is not "
               f"proved (no power/Stein certificate of the matrix, analysis.matrix_verdict: "
               f"e.g. a radius within rounding of 1); the pieces there are taken from the "
               f"radius as computed")
        note = why if note.startswith("NOT certified: no edge result") and not notes \
            else f"{why}; {note}"
    from .stability.intervals import _rotates

    if (certified or edge_unproved) and _rotates(task):
        # (a set NOT certified by an unproved vertex verdict names this too)
        # the cone's rotation factors as computed (audit6): the Edge Theorem's
        # D-decompositions and the vertices' sets take them from plant_arrays;
        # a fixture's quadrature factors by an estimate (audit7)
        from symbolic.plant_inputs import _rotation_rel

        at = {**design, **{a: box[a][0] for a in box}}
        try:
            rel = _rotation_rel(task, user, at, fixtures=True)
        except ValueError:  # a fixture whose factor is not per coordinate (m > 1)
            rel = 0.0 if not task == "rcm" else math.inf
        if not rel <= 0.1 * used:
            certified = False
            who = "the cone's" if task == "rcm" else "the fixture's (estimated)"
            note = (f"NOT certified: {who} rotation factors are rounded to a relative "
                    f"{rel:.2g} (a large turn per tick), above a tenth of the tolerance "
                    f"{used:g}: the set is that of the factors as computed; {note}")
    worst = _worst_operators(total)
    if not certified and "sampled" not in method:
        warnings.warn(note, _warning_class(), stacklevel=2)
    from symbolic.controller import controller_dynamics

    # what the certificate's rounding rests on (StableSet.rounding; audit9)
    tick = controller_dynamics(design.get("force_filter_hz"), design.get("virtual_mass", 0.0),
                               design.get("velocity_bandwidth_hz"), task=task).active
    rounding = ("computed" if tick and "branch and bound" in methods else
                "eigenvalues" if "edge theorem" in methods or "sampled" in method else "bounded")
    if certified and rounding == "computed":
        note += ("; the branch and bound's rounding (the tick model's family, "
                 "analysis.robust_ctrl) is bounded for the evaluation of the tick matrices "
                 "as computed (verified determinants, analysis.verified_det), not for their "
                 "own float64 construction from the model's parameters")
    return StableSet(parameter="k_d", intervals=tuple((p["lo"], p["hi"]) for p in total),
                     method=method, tolerance=used, bounds=(0.0, 1.0), dt=dt,
                     design={**dict(task=task, user=user), **design, **box},
                     closed=tuple((bool(p["lo_closed"]), False) for p in total),
                     certified=certified, note=note, worst=tuple(worst),
                     box={k: tuple(v) for k, v in box.items()}, rounding=rounding)


def _coupled_rotation_guard(res, task, user, fixed, box):
    """A coupled fixture's box set NOT certified where its per-tick matrices
    on a moving reference are rounded beyond a tenth of its tolerance
    (:func:`analysis.stability.intervals._with_rotation_check` at the box's
    lower corner; :func:`symbolic.plant_inputs._coupled_rotation_rel`, an
    estimate; audit9: the check of the scalar loops gave 0 here)."""
    from .stability import _design
    from .stability.intervals import _with_rotation_check

    if not res.certified:
        return res
    design = _design(task, user, fixed, func="stable_kd_intervals", exclude=("k_d",))
    out = _with_rotation_check(res, task, user, design,
                               {a: float(v[0]) for a, v in box.items()})
    if out is not res:
        warnings.warn(out.note, _warning_class(), stacklevel=3)
    return out


# --------------------------------------------------------------------------
# margins over a box
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustMargins:
    """Margins of a design over an operator box (worst over the box).

    Attributes
    ----------
    k_d : float
        The design's gain.
    stable : bool
        ``k_d`` lies in the robust set (:attr:`stable_set`; proved when
        ``stable_set.certified``).
    certified : bool
        ``stable_set.certified``: the set, ``kd_min``/``kd_max`` and the gain
        margins hold for every operator in the box; False also where ``k_d``
        lies within ``stable_set.tolerance`` of an interior end of its piece
        (the pieces are proved with their ends moved in by the tolerance:
        stability there is not proved).
    gain_margin, lower_gain_margin : float or None
        Factors on ``g = k_d / (1 - k_d)`` to the ends of the robust piece
        holding ``k_d`` (inf / None where there is none): the worst over the
        box, from the robust set.
    kd_min, kd_max : float or None
        Ends of that piece.
    gain_margin_operator : dict or None
        The operator setting ``kd_max`` (:attr:`StableSet.worst`).
    phase_margin_deg, delay_margin_s, disk_margin : float or None
        The smallest found (the sampled operators: vertices and centre of
        the box at the enumerated delays, for more than 3 delays at the
        first, middle and last one and those of the robust set's worst
        operators; also the operators the branch and bound finds, which
        covers every delay): an UPPER bound of the worst case, attained by
        :attr:`worst_operator`.
    phase_margin_bounds, delay_margin_bounds, disk_margin_bounds : tuple or None
        ``(lower, upper)`` where the worst case over the box is certified
        (:mod:`analysis.robust_rotation`: ``lower`` proved for every
        operator, ``upper`` the margin of a real one), None where not.
    proved : dict
        ``{"phase_margin_deg": bool, "delay_margin_s": bool, "disk_margin":
        bool}``: which worst-case margins are proved (the lower bound).
    worst_operator : dict
        Per margin, the operator giving the smallest value found.
    sampled : int
        Operators sampled for the phase, delay and disk margins.
    stable_set : StableSet
        The robust ``k_d`` set.
    note : str
        What is proved and what is sampled.
    spectral_radius : float
        The largest over the sampled operators at ``k_d``.
    """

    k_d: float
    stable: bool
    certified: bool
    gain_margin: float | None
    lower_gain_margin: float | None
    kd_min: float | None
    kd_max: float | None
    gain_margin_operator: dict | None
    phase_margin_deg: float | None
    delay_margin_s: float | None
    disk_margin: float | None
    worst_operator: dict = field(default_factory=dict)
    phase_margin_bounds: tuple | None = None
    delay_margin_bounds: tuple | None = None
    disk_margin_bounds: tuple | None = None
    proved: dict = field(default_factory=dict)
    sampled: int = 0
    stable_set: object = None
    note: str = ""
    spectral_radius: float = math.nan

    @property
    def verified(self):
        """True when ``k_d`` is in the robust set and the set is certified."""
        return bool(self.stable and self.certified)

    def to_dict(self):
        """JSON-ready dict (infinities as None)."""
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {"k_d": self.k_d, "stable": self.stable, "certified": self.certified,
                "gain_margin": num(self.gain_margin),
                "gain_margin_infinite": self.gain_margin == math.inf,
                "lower_gain_margin": num(self.lower_gain_margin),
                "kd_min": num(self.kd_min), "kd_max": num(self.kd_max),
                "gain_margin_operator": self.gain_margin_operator,
                "phase_margin_deg": num(self.phase_margin_deg),
                "delay_margin_s": num(self.delay_margin_s),
                "disk_margin": num(self.disk_margin),
                "worst_operator": self.worst_operator, "sampled": self.sampled,
                "phase_margin_bounds": None if self.phase_margin_bounds is None
                else [num(x) for x in self.phase_margin_bounds],
                "delay_margin_bounds": None if self.delay_margin_bounds is None
                else [num(x) for x in self.delay_margin_bounds],
                "disk_margin_bounds": None if self.disk_margin_bounds is None
                else [num(x) for x in self.disk_margin_bounds],
                "proved": dict(self.proved),
                "box": self.stable_set.to_dict()["box"], "note": self.note}


def robust_margins(task, user, *, certify_disk=True, **params):
    """Margins of a design for every operator in a box.

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.margins`.
    **params
        Its keywords (``k_d`` included); those of :data:`BOX_KEYWORDS` may
        be ranges ``(lo, hi)``.
    certify_disk : bool, optional
        Bracket the worst disk margin too (default; a design search that
        requires none passes False: it costs a branch and bound).

    Returns
    -------
    RobustMargins
        Gain margins from the robust set (:func:`robust_stable_kd`, proved
        where it is certified); phase, delay and disk margins bracketed by
        branch and bound where the set is certified
        (:mod:`analysis.robust_rotation`: a proved lower bound within 0.1 %
        of the smallest margin found; the disk margin with the disc of
        gains of the balanced disk as the extra axis), else the smallest
        over the box's vertices and centre (an upper bound, NOT proved).
    """
    from .margins import margins
    from .stability import _design

    fixed, box = split_box(params)
    if "k_d" not in fixed:
        from models.params import paper_design

        fixed["k_d"] = paper_design(task, user)["k_d"]
    k_d = float(fixed.pop("k_d"))
    s = robust_stable_kd(task, user, **fixed, **box)
    piece = s.piece(k_d)
    band = ""  # k_d within the tolerance of an interior end: in no proved range
    if piece is not None:
        t = float(s.tolerance)
        c_lo = s._ends_closed(s.intervals.index(piece))[0]
        if piece[1] < 1.0 and k_d > piece[1] - t:
            band = f"{piece[1]:.10g}"
        elif not (piece[0] == 0.0 and c_lo) and k_d < piece[0] + t:
            band = f"{piece[0]:.10g}"
    g = k_d / (1.0 - k_d)
    gm = lgm = lo = hi = op_hi = None
    if piece is not None:
        lo, hi = piece
        gm = math.inf if hi >= 1.0 else (hi / (1.0 - hi)) / g if g > 0 else math.inf
        lgm = (lo / (1.0 - lo)) / g if lo > 0 and g > 0 else None
        op_hi = next((w["operator"] for w in s.worst if w["end"] == "hi"
                      and w["k_d"] == hi), None)
    # sampled: vertices and centre of the box (each delay value)
    design = _design(task, user, fixed, func="margins", exclude=("k_d",))
    axes = [a for a in _AXES if a in box]
    corners = [dict(zip(axes, c)) for c in itertools.product(*(box[a] for a in axes))]
    corners.append({a: 0.5 * (box[a][0] + box[a][1]) for a in axes})
    delays = _delay_values(design, box)
    # the point margins are sampled at the first, middle and last delay and
    # at the delays of the robust set's worst operators (the brackets below
    # take every delay): 782 margins calls for 46 delays cost most of the
    # box's margins, 17 x 4 do not
    keep = set(delays) if len(delays) <= 3 else (
        {delays[0], delays[len(delays) // 2], delays[-1]}
        | {w["operator"]["human_delay"] for w in s.worst if "human_delay" in w["operator"]})
    ops = [dict(c, **({} if d is None else {"human_delay": d})) for c in corners
           for d in delays if d in keep]
    worst, vals = {}, {"phase_margin_deg": None, "delay_margin_s": None, "disk_margin": None}
    rho = -math.inf
    if piece is None:
        from .spectral import loop_spectral_radius

        rho = max(float(loop_spectral_radius(task, user, k_d=k_d, **{**fixed, **op})[0])
                  for op in ops)
    if piece is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            for op in ops:
                m = margins(task, user, python_control=False, k_d=k_d, **{**fixed, **op})
                rho = max(rho, float(m.spectral_radius))
                for key in vals:
                    v = getattr(m, key)
                    v = -math.inf if v is None else v  # unstable operator: no margin
                    if vals[key] is None or v < vals[key]:
                        vals[key], worst[key] = v, {k: float(x) for k, x in op.items()}
        for key in vals:
            if vals[key] == -math.inf:
                vals[key] = None
    bounds, proved, why = {}, {"phase_margin_deg": False, "delay_margin_s": False,
                               "disk_margin": False}, ""
    if piece is not None and s.certified and k_d > 0 and not band:
        bounds, why, _ = _certified_rotations(
            task, user, design, axes, box, delays, k_d,
            which=("phase", "delay") + (("disk",) if certify_disk else ()))
        for key, (lower, upper, op) in bounds.items():
            v = vals[key]
            if v is not None and abs(v) < upper:   # a sampled operator below it
                upper, op = abs(v), worst[key]
            if lower is not None and lower > upper * (1 + 1e-9):  # pragma: no cover
                lower, why = None, f"{why}; {key}: proved bound above a real operator's"
            bounds[key] = (lower, upper, op)
            vals[key], worst[key] = upper, op
            proved[key] = lower is not None
    pm_b = bounds.get("phase_margin_deg")
    dm_b = bounds.get("delay_margin_s")
    dk_b = bounds.get("disk_margin")
    items = (("phase margin", pm_b, " deg", "phase_margin_deg"),
             ("delay margin", dm_b, " s", "delay_margin_s"),
             ("disk margin", dk_b, "", "disk_margin"))
    if any(proved.values()):
        # the bracket printed outward: its lower end down, its upper end up
        parts = [(f"{lab} worst over the box in [{format_end(b[0], '.6g', 'hi')}, "
                  f"{format_end(b[1], '.6g', 'lo')}]{u}"
                  if math.isfinite(b[0]) else f"{lab} infinite: no operator of the box has "
                  f"a gain crossover") + " (certified: branch and bound with the loop's "
                 + ("disc of gains" if key == "disk_margin" else "rotation")
                 + " as one more axis)"
                 for lab, b, u, key in items if proved[key]]
        rest = [lab for lab, _, _, key in items if not proved[key]]
        tail = (f"; {', '.join(rest)}: the smallest over {len(ops)} sampled operators, an "
                f"upper bound of the worst case, NOT proved ({why or 'not computed'})"
                if rest else "")
        note = ("gain margins and kd_min/kd_max from the robust k_d set (certified, "
                f"{s.method}); " + "; ".join(parts) + tail)
    else:
        note = ("gain margins and kd_min/kd_max from the robust k_d set ("
                + ("certified" if s.certified else "NOT certified") + f", {s.method}); "
                f"phase, delay and disk margins: the smallest over {len(ops)} sampled "
                f"operators (vertices and centre), an upper bound of the worst case, not "
                f"proved" + (f" ({why})" if why else ""))
    if s.certified and s.rounding != "bounded":  # StableSet.rounding (audit9)
        from .stability.results import _ROUNDING_TEXT

        note += f"; the k_d set's certificate: {_ROUNDING_TEXT.get(s.rounding, s.rounding)}"
    if band:
        note = (f"NOT proved at k_d = {k_d:.10g}: within the set's tolerance "
                f"{s.tolerance:g} of its end {band}, and the set is proved with its ends "
                f"moved in by that tolerance; " + note)
    return RobustMargins(k_d=k_d, stable=piece is not None,
                         certified=bool(s.certified) and not band,
                         gain_margin=gm, lower_gain_margin=lgm, kd_min=lo, kd_max=hi,
                         gain_margin_operator=op_hi, worst_operator=worst,
                         phase_margin_bounds=(pm_b[:2] if proved["phase_margin_deg"]
                                              else None),
                         delay_margin_bounds=(dm_b[:2] if proved["delay_margin_s"]
                                              else None),
                         disk_margin_bounds=dk_b[:2] if proved["disk_margin"] else None,
                         proved=proved, sampled=len(ops), stable_set=s, note=note,
                         spectral_radius=rho, **vals)


def _certified_rotations(task, user, design, axes, box, delays, k_d,
                         which=("phase", "delay")):
    """Certified brackets of the worst phase and delay margins over the box
    (every operator stable at ``k_d``, proved by the caller), over every
    enumerated delay (one bracket for all of them,
    :func:`analysis.robust_rotation.worst_margins_common`):
    ``({key: (lower or None, upper, operator)}, why, cells)``; ``why`` says
    what is not proved (each unproved margin's reason, joined by "; "),
    ``cells`` the operator cells used."""
    import symbolic

    from . import robust_bnb, robust_rotation

    fams, dts = [], []
    for delay in delays:
        dsg = dict(design)
        if delay is not None:
            dsg["human_delay"] = delay
        try:
            fams.append(robust_bnb.family(task, user, dsg, axes, box))
        except robust_bnb.NoFamily as exc:
            return {}, f"no checked polynomial family: {exc}", 0
        dts.append(symbolic.plant_arrays(task, user, k_d=k_d,
                                         **{**dsg, **{a: box[a][0] for a in axes}}).dt)
    res = robust_rotation.worst_margins_common(fams, k_d, dts[0], which=which)
    out, whys, cells = {}, [], 0
    for key, name in (("phase_margin_deg", "phase"), ("delay_margin_s", "delay"),
                      ("disk_margin", "disk")):
        if name not in res:
            continue
        r = res[name]
        cells += r["cells"]
        delay = delays[r["family"]]
        op = dict(r["operator"], **({} if delay is None else {"human_delay": delay}))
        if not r["certified"]:  # every unproved margin's own reason, in order
            whys.append(f"{name}: {r['why']}" if r.get("why") else
                        f"{name}: {len(r['undecided'])} operator sub-box(es) undecided "
                        f"at the work bound")
        out[key] = (r["lower"] if r["certified"] else None, r["upper"], op)
    return out, "; ".join(whys), cells
