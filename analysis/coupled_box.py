r"""Operator boxes on coupled ``m x m`` fixtures (issues 13 and 14).

:func:`coupled_box_kd` is :func:`analysis.robust.robust_stable_kd` for a
fixture whose error components couple (a tube about a helix,
:mod:`analysis.coupled`): the ``k_d`` set stable for the operators of a box
of ``arm_mass``, ``arm_damping``, ``arm_stiffness``, ``human_gain`` (ranges)
and ``human_delay`` (whole ticks, enumerated).

What holds for the ``m x m`` loop
--------------------------------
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
lifted), and neither scalar certificate applies as it stands (checked on
the model: :func:`structure` measures the rank).

Where the coefficient matrices commute (``B_e``'s flow ``e^{T B_e}``,
``B_h`` and every tick's ``B_m``, all of the form ``a I + b J`` for a frame
that only turns), one constant change of basis would split the loop into
``m`` scalar channels (complex conjugate pairs), each with the scalar
structure.  The built-in helix tube does not: its curvature adds a
symmetric part that differs from tick to tick (:func:`structure` reports
the largest relative commutator; 3e-9 to 1e-5 at the designs measured), so
the loop is coupled exactly and the channels do not exist.

What is proved
--------------
The candidates are the intersection of the exact stable sets of sampled
operators (the box's vertices and centre, every enumerated delay; each set
certified by :func:`analysis.coupled.coupled_kd_intervals`, the rank-``m``
method).  At the tick rate (``N = 1``: degree ``m`` per axis, ``2 m`` in total) each candidate
is then proved for the whole box by the branch and bound of
:mod:`analysis.coupled_bnb`, which takes ``g`` as one more axis of the
family (method ``"branch and bound (m x m loop, gain axis)"``; certified
unless a sub-box stays undecided).  Lifted (the paper's camera, ``N = 10``)
the family has degree ``m N = 20`` per axis (``2 m N = 40`` in total), so
``21^(d + 1)`` or more interpolation nodes of the 94-state loop (441 for
one arm axis, 194 481 for three), and the worst operator is interior (the
arm's mass, as on the scalar path), so the cells at the fold must be small
in the gain and the operator together: a first attempt with one arm axis
(0.5-1.5 kg, degree 20 per axis) left 7520 of 20 011 cells undecided after
594 s (load 10).  It is not attempted: the result is the sampled operators'
intersection, ``certified=False``, method ``"sampled operators (m x m
loop)"``: the NECESSARY side only; every ``k_d`` outside it is unstable for
the operator named in :attr:`StableSet.worst` (a real counterexample), and
nothing inside is proved for the rest of the box.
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


def _certify(task, user, design, axes, box, delays, pieces, tol, m):
    """The certified route of :mod:`analysis.coupled_bnb` at the tick rate
    (``N = 1``, degree ``m`` per axis), or None (lifted: the module docstring
    says why; or no checked family)."""
    import warnings

    from symbolic.timing import structure_of

    from . import coupled_bnb
    from .coupled import coupled_kd_intervals
    from .robust import _worst_operators
    from .robust_bnb import NoFamily
    from .stability import StabilityWarning, StableSet

    st = structure_of(servo_period=design["servo_period"],
                      servo_delay=design.get("servo_delay", 0.0),
                      sensor_period=design.get("sensor_period"),
                      sensor_latency=design.get("sensor_latency", 0.0))
    N = st.sensor_ticks
    if N != 1 or coupled_bnb.node_count(m, N, len(axes)) > coupled_bnb.MAX_NODES:
        return None
    out, ok, cells, counter, undecided, source = [], True, 0, 0, [], ""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        for p in pieces:
            piece = dict(p)
            for delay in delays:
                dsg = dict(design, **({} if delay is None else {"human_delay": delay}))

                def crossings_of(op, dsg=dsg):
                    s = coupled_kd_intervals(task, user, {**dsg, **op})
                    return ([a for a, _ in s.intervals if a > 0]
                            + [b for _, b in s.intervals if b < 1])
                try:
                    r = coupled_bnb.certify_box_piece(task, user, dsg, axes, box, piece, tol,
                                                      2 * m * N, crossings_of)
                except NoFamily:
                    return None
                if r is None:
                    piece = None
                    break
                for key in ("worst_lo", "worst_hi"):
                    if r[key] is not None and r[key] is not piece[key] and delay is not None:
                        r[key] = dict(r[key], human_delay=delay)
                ok &= r["certified"]
                cells += r["cells"]
                counter += r["counterexamples"]
                undecided += r["undecided"]
                source = r["source"]
                piece = {k: r[k] for k in ("lo", "hi", "lo_closed", "worst_lo", "worst_hi")}
            if piece is not None:
                out.append(piece)
    if ok:
        note = (f"certified for every operator in the box: zero exclusion by branch and bound "
                f"over the operator and the gain together (analysis.coupled_bnb: {cells} cells, "
                f"{counter} counterexample searches; Chebyshev enclosures of total degree "
                f"{2 * m} from {source}); each piece is proved from its ends moved in by {tol:g}, "
                f"and its interior ends are unit-circle crossings of the worst operator found "
                f"(the robust boundary lies within {tol:g} of them); the rounding is bounded "
                f"for the evaluation of the closed-loop matrices as computed, not for their "
                f"own float64 construction from the model's parameters")
    else:
        show = "; ".join(", ".join(f"{a} {lo:.6g}:{hi:.6g}" for a, (lo, hi) in b.items())
                         for b in undecided[:3])
        note = (f"NOT certified: the branch and bound over the operator and the gain left "
                f"{len(undecided)} sub-box(es) undecided ({show}); the pieces are an upper "
                "bound of the robust set (the worst operators found are real "
                "counterexamples), nothing inside is proved for those sub-boxes")
        warnings.warn(note, StabilityWarning, stacklevel=4)
    worst = _worst_operators(out)
    return StableSet(parameter="k_d", intervals=tuple((p["lo"], p["hi"]) for p in out),
                     method="branch and bound (m x m loop, gain axis)"
                     + (" + enumeration" if "human_delay" in box else ""),
                     tolerance=tol, bounds=(0.0, 1.0), dt=design["servo_period"],
                     design={**dict(task=task, user=user), **design, **box},
                     closed=tuple((bool(p["lo_closed"]), False) for p in out),
                     certified=bool(ok), note=note, worst=tuple(worst),
                     box={k: tuple(v) for k, v in box.items()},
                     rounding="computed")  # analysis.coupled_bnb: verified determinants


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
    cert = _certify(task, user, design, axes, box, delays, total, tol, sk["m"])
    if cert is not None:
        return cert
    why = (f"the operator enters the {sk['m']} x {sk['m']} tick matrix with rank "
           f"{sk['operator_rank']} and the fixture gain with rank {sk['m']}, so the "
           f"characteristic polynomial is of degree {sk['m']} in g and in the operator "
           "(the Edge Theorem and the branch and bound need rank one: affine in g); ")
    why += ("its coefficient matrices commute (the loop splits into channels, not used "
            "here)" if sk["decouples"] else
            f"its coefficient matrices do not commute (largest relative commutator "
            f"{sk['commutator']:.2g}), so the loop does not split into scalar channels")
    why += ("; the branch and bound with the gain as an axis (analysis.coupled_bnb) runs "
            "at the tick rate only: lifted, the family has degree m N per axis "
            "(analysis.coupled_box docstring: measured too slow)")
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
