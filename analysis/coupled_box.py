r"""Operator boxes on coupled ``m x m`` fixtures (issues 13 and 14).

:func:`coupled_box_kd` is :func:`analysis.robust.robust_stable_kd` for a
fixture whose error components couple (a tube about a helix,
:mod:`analysis.coupled`): the ``k_d`` set stable for the operators of a box
of ``arm_mass``, ``arm_damping``, ``arm_stiffness``, ``human_gain`` (ranges)
and ``human_delay`` (whole ticks, enumerated).

What holds for the ``m x m`` loop, and why the result is not certified
----------------------------------------------------------------------
The certificates of the scalar loops use two facts (:mod:`analysis.robust`,
:mod:`analysis.robust_bnb`): the operator enters the tick matrix with rank
one, so the characteristic polynomial is affine in the operator at the tick
rate and of degree ``N`` per axis lifted (``N`` ticks a camera frame); and
the fixture gain ``g = k_d / (1 - k_d)`` multiplies one column, so the
polynomial is affine in ``g`` (the branch and bound's row test takes the
convex hull of the sets at the two ends of a gain interval).  In the ``m x
m`` loop (:mod:`symbolic.fixture_mimo`) the same arm acts on every
component, but through the human's coefficient matrix: the operator's
force enters as ``B_h (x) M_h(q)`` with ``M_h`` affine and rank one in ``q``,
which is rank ``m`` in the tick matrix, and the fixture's ``m`` error
inputs give ``g`` rank ``m`` too.  So the characteristic polynomial is of
degree ``m`` in ``g`` and in the operator at the tick rate (``m N`` per axis
lifted), and neither certificate applies as it stands (checked on the
model: :func:`structure` measures the rank).

Where the coefficient matrices commute (``B_e``'s flow ``e^{T B_e}``,
``B_h`` and every tick's ``B_m``, all of the form ``a I + b J`` for a frame
that only turns), one constant change of basis would split the loop into
``m`` scalar channels (complex conjugate pairs), each with the scalar
structure.  The built-in helix tube does not: its curvature adds a
symmetric part that differs from tick to tick (:func:`structure` reports
the largest relative commutator; 1e-7 to 1e-5 at the paper's path design),
so the loop is coupled exactly and the channels do not exist.

The result is therefore the intersection of the exact stable sets of
sampled operators (the box's vertices and centre, every enumerated delay;
each set certified by :func:`analysis.coupled.coupled_kd_intervals`, the
rank-``m`` method): the NECESSARY side only.  ``certified=False``, method
``"sampled operators (m x m loop)"``; every ``k_d`` outside it is unstable
for the operator named in :attr:`StableSet.worst` (a real
counterexample), and nothing inside is proved for the rest of the box.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["coupled_box_kd", "structure"]


def structure(task, user, design):
    """What the ``m x m`` loop's structure allows (module docstring).

    Parameters
    ----------
    task : models.fixtures.Fixture or str
    user : str
    design : dict
        Scalar plant keywords (``k_d`` included or not).

    Returns
    -------
    dict
        ``m``; ``operator_rank`` (the rank of the operator's term in the
        tick matrix, ``m`` for the same arm on every component);
        ``commutator`` (the largest ``||X Y - Y X|| / (||X|| ||Y||)`` over the
        coefficient matrices: 0 when they commute, i.e. the loop splits into
        channels); ``decouples`` (commutator below 1e-12).
    """
    from scipy.linalg import expm

    from models.fixtures.registry import as_task
    from symbolic.fixture_mimo import coefficient_model, tick_parts

    fx = as_task(task)
    kw = dict(design)
    kw.setdefault("k_d", 0.3)
    md = coefficient_model(fx, user, **kw)
    mats = [expm(md["T"] * np.asarray(md["Be"])), np.asarray(md["Bh"])]
    mats += list(np.asarray(md["Bm"]))
    worst = 0.0
    for X, Y in itertools.combinations(mats, 2):
        nx, ny = np.linalg.norm(X), np.linalg.norm(Y)
        if nx > 0 and ny > 0:
            worst = max(worst, float(np.linalg.norm(X @ Y - Y @ X) / (nx * ny)))
    m = fx.m
    rank = 0
    if user == "human":
        from symbolic.fixture_mimo import _kron_blocks

        _, Mh, _, _ = tick_parts(md["st"], md["T"], md["Kh"], True, md["arm"], md["cd"],
                                 np.asarray(md["p"]["c"]), np.asarray(md["p"]["c_tau"]))
        op = _kron_blocks(np.asarray(md["Bh"]), Mh)
        sv = np.linalg.svd(op, compute_uv=False)
        rank = int(np.sum(sv > 1e-9 * max(sv[0], 1e-300))) if sv.size else 0
    return dict(m=m, operator_rank=rank, commutator=worst, decouples=worst < 1e-12)


def coupled_box_kd(task, user, params, *, tol=1e-8):
    """The ``k_d`` set of a coupled fixture for an operator box (module
    docstring: the sampled operators' exact sets, NOT certified).

    Parameters
    ----------
    task : models.fixtures.Fixture or str
    user : {"human"}
    params : dict
        Keywords of :func:`analysis.stable_kd_intervals` but ``k_d``; those
        of :data:`analysis.robust.BOX_KEYWORDS` may be ranges ``(lo, hi)``.
    tol : float
        Boundary tolerance (accepted for the signature of
        :func:`analysis.robust.robust_stable_kd`; each sampled operator's set
        is exact to its own tolerance).

    Returns
    -------
    analysis.stability.StableSet
        ``certified=False``; ``method`` ``"sampled operators (m x m loop)"``;
        ``worst`` the operator setting each end; ``box`` the ranges; the
        note names the structure found (:func:`structure`).
    """
    import warnings

    from .coupled import coupled_kd_intervals
    from .robust import _AXES, _delay_values, _intersect, split_box
    from .stability import StabilityWarning, StableSet, _design

    fixed, box = split_box(params)
    if user != "human":
        raise ValueError(f"a range of {tuple(box)} needs user='human' (got {user!r})")
    design = _design(task, user, fixed, func="stable_kd_intervals", exclude=("k_d",))
    axes = tuple(a for a in _AXES if a in box)
    corners = [dict(zip(axes, c)) for c in itertools.product(*(box[a] for a in axes))]
    centre = {a: 0.5 * (box[a][0] + box[a][1]) for a in axes}
    delays = _delay_values(design, box)
    total, n_ops, all_exact, dt = None, 0, True, math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        for delay in delays:
            for op in corners + [centre]:
                op = dict(op, **({} if delay is None else {"human_delay": delay}))
                s = coupled_kd_intervals(task, user, {**design, **op})
                n_ops += 1
                all_exact &= bool(s.certified)
                dt = s.dt
                rec = {k: float(v) for k, v in op.items()}
                pcs = [dict(lo=lo, hi=hi, lo_closed=bool(cl[0]),
                            worst_lo=rec if lo > 0 else None,
                            worst_hi=rec if hi < 1 else None)
                       for (lo, hi), cl in zip(s.intervals, s.closed or
                                               [(lo == 0.0, False) for lo, _ in s.intervals])]
                total = pcs if total is None else _intersect(total, pcs)
    sk = structure(task, user, {**design, **centre,
                                **({} if delays[0] is None else {"human_delay": delays[0]})})
    why = (f"the operator enters the {sk['m']} x {sk['m']} tick matrix with rank "
           f"{sk['operator_rank']} and the fixture gain with rank {sk['m']}, so the "
           f"characteristic polynomial is of degree {sk['m']} in g and in the operator "
           "(the Edge Theorem and the branch and bound need rank one: affine in g); ")
    why += ("its coefficient matrices commute (the loop splits into channels, not used "
            "here)" if sk["decouples"] else
            f"its coefficient matrices do not commute (largest relative commutator "
            f"{sk['commutator']:.2g}), so the loop does not split into scalar channels")
    note = (f"NOT certified: {why}. The pieces are the intersection of the exact stable "
            f"sets of {n_ops} sampled operators (the box's vertices and centre"
            + (", every enumerated delay" if "human_delay" in box else "")
            + "; each the rank-m set of analysis.coupled"
            + ("" if all_exact else ", some of them NOT certified themselves")
            + "): a necessary condition; the worst operator found destabilises every "
            "k_d outside them, nothing inside is proved for the whole box")
    worst = []
    for p in total:
        for end, key in (("lo", "worst_lo"), ("hi", "worst_hi")):
            if p[key] is not None and 0.0 < p[end] < 1.0:
                worst.append({"k_d": p[end], "end": end, "operator": dict(p[key])})
    warnings.warn(note, StabilityWarning, stacklevel=3)
    return StableSet(parameter="k_d", intervals=tuple((p["lo"], p["hi"]) for p in total),
                     method="sampled operators (m x m loop)"
                     + (" + enumeration" if "human_delay" in box else ""),
                     tolerance=tol, bounds=(0.0, 1.0), dt=dt,
                     design={**dict(task=task, user=user), **design, **box},
                     closed=tuple((bool(p["lo_closed"]), False) for p in total),
                     certified=False, note=note, worst=tuple(worst),
                     box={k: tuple(v) for k, v in box.items()})
