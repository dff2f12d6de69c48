"""The validation: the simulator's ``k_d`` boundary against the linear one.

:func:`validate_boundaries`, the batched grid bisection in ``ln g`` of
:mod:`analysis.validate` (section "Search"), with its limits
:data:`MAX_SAMPLES` and :data:`MIN_RESOLUTION`.
"""

from __future__ import annotations

import math
import os
import time as _time

import numpy as np

from .._common import _g_from_kd, _kd_from_g, _spectral_radius
from ..stability import stable_kd_intervals_batch
from .cases import _BATCH_KEYWORDS, ValidationCase, validation_cases
from .floquet_reference import _floquet_many
from .growth import classify_growth
from .plan import (_SETTLE_DECAY, _curvature_windows, _first_upper, _plan, _plant_A,
                   _target_boundary, linear_model_rotates, rotation_angle)
from .results import CaseValidation, ExcludedCase, ValidationResult
from .runs import _simulate_round

__all__ = ["MAX_SAMPLES", "MIN_RESOLUTION", "validate_boundaries"]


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


#: Envelope of the linear range above the initial error: ``g s |e0|``.
_E0_GSE = 1e-5


#: A full-simulator case whose growth rates at both bracket ends are below
#: this fraction of the linear model's there is *unresolved*: its twin
#: difference has settled on a neutral mode (the phase along the curved
#: path) and the envelope is flat, so the crossing is not measured.
_FLAT = 0.01

_UNRESOLVED = ("unresolved: flat envelope at both bracket ends (below 1 % of "
               "the linear rates; the neutral phase mode along the path)")


def _canonical_with_arm(human):
    """True for :meth:`HumanModel.canonical` with (or without) an arm."""
    from dataclasses import replace

    return replace(human, arm_mass=0.0, arm_damping=0.0,
                   arm_stiffness=0.0).is_canonical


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


def validate_boundaries(cases=None, *, resolution=0.002, kappa=1.0, points=12,
                        gamma=1.3, floor=1e-4, ceiling=1e2, max_samples=40000,
                        progress=None, model="canonical", human=None,
                        floquet=True, floquet_workers=None, workers=1):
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
    workers : int
        Processes over which the groups of cases (one task, user and
        simulator structure each) are validated, in [1, 64] (default 1: this
        process).  Each group's work reads only its own cases, so the result
        is the same for every ``workers``; ``progress`` is then called as
        each group's search is collected.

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
    workers = check_int(workers, "workers", 1, 64)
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
    groups = [(key, idx, tuple(cases[i] for i in idx)) for key, idx in groups.items()]
    results = [None] * len(cases)
    plan_kw = dict(human=human, gamma_wide=gamma_wide, resolution=resolution,
                   kappa=kappa, max_samples=max_samples, model=model)
    search_kw = dict(points=points, gamma=gamma, gamma_wide=gamma_wide, floor=floor,
                     ceiling=ceiling, model=model, human=human,
                     model_rotates=model_rotates, floquet=floquet)
    workers = min(workers, len(groups))
    if workers > 1:
        from .._cli import worker_pool

        with worker_pool(workers) as pool:
            # stage 1 (linear pieces, plan) of every group, then the searches,
            # longest first (the simulated samples, weighted by the cost of a
            # sample) so that the workers finish together
            planned = list(pool.map(_group_plan_args, [
                (task, user, struct, gc, plan_kw) for (task, user, struct), _, gc in groups]))
            order = sorted((g for g in range(len(groups)) if planned[g][1] is not None),
                           key=lambda g: -_search_cost(planned[g][1]))
            futures = {g: pool.submit(_group_search, planned[g][1], **search_kw)
                       for g in order}
            searched = {}
            for g in order:
                searched[g] = futures[g].result()
                if progress is not None:
                    for message in searched[g][2]:
                        progress(message)
    else:
        planned, searched = [], {}
        for g, ((task, user, struct), _, gc) in enumerate(groups):
            planned.append(_group_plan(task, user, struct, gc, **plan_kw))
            if planned[g][1] is not None:
                searched[g] = _group_search(planned[g][1], progress=progress, **search_kw)
    # the Floquet references of the sine-path cases, all groups' in one pool
    jobs = [(g, m, job) for g in sorted(searched) for m, job in searched[g][1]]
    if jobs:
        fw = floquet_workers if floquet_workers is not None else min(2, os.cpu_count() or 1)
        refs = _floquet_many([job for _, _, job in jobs], fw)
    else:
        refs = []
    floq = {}
    for (g, m, _), ref in zip(jobs, refs):
        floq.setdefault(g, {})[m] = ref
    for g, (_, idx, gc) in enumerate(groups):
        for j, r in planned[g][0]:
            results[idx[j]] = r
        if g in searched:
            st, _, _, calls = searched[g]
            stats["calls"] += calls["calls"]
            stats["ticks"] += calls["ticks"]
            for j, r in _group_results(st, gc, floq.get(g, {}), kappa=kappa, model=model,
                                       gamma_wide=gamma_wide):
                results[idx[j]] = r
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


# ------------------------------------------------------------- one group
# The cases of one group (task, user, simulator structure) are validated in
# three stages: _group_plan (the linear pieces, the excluded cases, the
# plan), _group_search (the simulate rounds, the diagnosis, the linear rates
# at the bracket ends, the Floquet jobs) and _group_results (the
# CaseValidation records, once the Floquet references are in).  Each stage
# reads only its group's cases, so groups may run in any order or process.


def _group_plan(task, user, struct, gcases, *, human, gamma_wide, resolution, kappa,
                max_samples, model):
    """Stage 1 of a group: ``(excluded, state)``; ``excluded`` lists
    ``(j, ExcludedCase)`` by the case's index ``j`` in ``gcases``, ``state``
    is None when every case is excluded."""
    scalars = dict(struct)
    # the linear model's keywords: the simulator's, and the operator's
    # arm impedance when the full simulator's operator has one
    lin_sc = dict(scalars)
    if user == "human" and human is not None and human.has_arm:
        lin_sc.update(arm_mass=human.arm_mass, arm_damping=human.arm_damping,
                      arm_stiffness=human.arm_stiffness, lever_arm=human.lever_arm)
    designs = [c.design() for c in gcases]
    arrays = {k: np.array([d[k] for d in designs]) for k in _BATCH_KEYWORDS}
    lin = stable_kd_intervals_batch(task, user, **lin_sc, **arrays)
    keep, kd_star, npieces, excl = [], [], [], []
    for j, case in enumerate(gcases):
        pieces = tuple(lin.intervals[j])
        kds, npc, reason = _target_boundary(pieces, gamma_wide)
        if reason is not None:
            excl.append((j, ExcludedCase(case, reason, pieces)))
            continue
        keep.append(j)
        kd_star.append(kds)
        npieces.append(npc)
    if not keep:
        return excl, None
    keep = np.array(keep)
    kd_star = np.array(kd_star)
    arr = {k: v[keep] for k, v in arrays.items()}
    plan = _plan(task, user, lin_sc, arr, kd_star, resolution=resolution,
                 kappa=kappa, max_samples=max_samples)
    if model == "full" and task == "path":
        plan = _curvature_windows(plan, arr, max_samples)
    n_samples = int(np.max(plan["settle"] + plan["meas"]))
    g_star = _g_from_kd(kd_star)
    s_err = float(scalars["error_scale"])
    return excl, dict(
        task=task, user=user, scalars=scalars, lin_sc=lin_sc, designs=designs,
        keep=keep, kd_star=kd_star, npieces=npieces, arr=arr, plan=plan,
        n_samples=n_samples,
        settle=n_samples - plan["meas"],      # each case measures its own n_meas
        g_star=g_star, e0=_E0_GSE / (g_star * gamma_wide * s_err))


def _group_plan_args(args):
    *pos, kw = args
    return _group_plan(*pos, **kw)


#: Relative cost of a simulated sample by (task, user), for the order in
#: which a worker pool takes the groups (measured: the path's frame loop
#: with the perfect user ~110 us a sample of 12-108 members, the human's
#: tick loop ~215 us, the cone's ~120 us); it orders the work, never the
#: results.
_SAMPLE_COST = {("path", "human"): 2.0}


def _search_cost(st):
    return st["n_samples"] * _SAMPLE_COST.get((st["task"], st["user"]), 1.0)


def _group_search(st, *, points, gamma, gamma_wide, floor, ceiling, model, human,
                  model_rotates, floquet, progress=None):
    """Stage 2 of a group: ``(state, floquet_jobs, messages, stats)``.

    The simulate rounds of the search (round 0, its wider retry, round 1),
    the diagnosis and the linear rates at the bracket ends, added to the
    ``state`` of :func:`_group_plan`; ``floquet_jobs`` lists ``(m, job)``
    (the kept case's index ``m``, the arguments of
    :func:`~analysis.validate.floquet_reference._floquet_resolve`);
    ``messages`` the progress lines (each also passed to ``progress`` as it
    comes), ``stats`` the simulate calls and member ticks.
    """
    task, user, scalars, lin_sc = st["task"], st["user"], st["scalars"], st["lin_sc"]
    designs, keep, arr, plan = st["designs"], st["keep"], st["arr"], st["plan"]
    kd_star, g_star, e0, settle = st["kd_star"], st["g_star"], st["e0"], st["settle"]
    n_samples = st["n_samples"]
    dt = plan["dt"]
    W = plan["window"]
    stats = {"calls": 0, "ticks": 0}
    messages = []

    def run(g_grid, rows):
        err, div = _simulate_round(task, user, scalars,
                                   {k: v[rows] for k, v in arr.items()},
                                   g_grid, e0[rows], n_samples, dt, stats,
                                   model, human)
        rate = np.full(g_grid.shape, np.nan)
        uns = np.zeros(g_grid.shape, bool)
        for r_i, row in enumerate(rows):
            ge = classify_growth(err[:n_samples + 1, r_i], initial_error=e0[row],
                                 settle=int(settle[row]), window=int(W[row]),
                                 floor=floor, ceiling=ceiling, diverged=div[r_i])
            rate[r_i], uns[r_i] = ge.rate, ge.unstable
        messages.append(f"{task}/{user} {len(rows)} cases x {g_grid.shape[1]} gains, "
                        f"{n_samples} samples of {dt:.4g} s")
        if progress is not None:
            progress(messages[-1])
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
    # the Floquet references' jobs of the sine-path cases (the simulator's
    # own periodic orbit; no arm impedance in that model)
    jobs = []
    if model == "full" and task == "path" and "arm_mass" not in lin_sc and floquet:
        jobs = [(m, (user, designs[keep[m]], float(lo_g[m]), float(hi_g[m]),
                     float(n_samples - plan["meas"][m]) * dt, n_samples * dt, human))
                for m in range(keep.size) if est[m] != "failed"]
    st = dict(st, tr=tr, lo_g=lo_g, hi_g=hi_g, est=est, r_lo=r_lo, r_hi=r_hi,
              g_sim=g_sim, delta=delta, kd_rot=kd_rot, rl_lo=rl_lo, rl_hi=rl_hi)
    return st, jobs, messages, stats


def _group_results(st, gcases, floq, *, kappa, model, gamma_wide):
    """Stage 3 of a group: ``(j, CaseValidation)`` of each kept case, with
    the Floquet references ``floq`` (kept index -> reference)."""
    keep, kd_star, g_star, plan = st["keep"], st["kd_star"], st["g_star"], st["plan"]
    est, tr, lo_g, hi_g = st["est"], st["tr"], st["lo_g"], st["hi_g"]
    r_lo, r_hi, rl_lo, rl_hi = st["r_lo"], st["r_hi"], st["rl_lo"], st["rl_hi"]
    npieces, delta, kd_rot, e0 = st["npieces"], st["delta"], st["kd_rot"], st["e0"]
    n_samples, settle = st["n_samples"], st["settle"]
    dt = plan["dt"]
    W = plan["window"]
    out = []
    for m, j in enumerate(keep):
        kl = float(kd_star[m])
        gs = float(st["g_sim"][m])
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
        fres = None
        if m in floq:
            kf, rf, fres, fnote = floq[m]
            note = ((note + "; ") if note else "") + fnote
        if fres is not None:
            resolved = fres
        elif not failed and model == "full":
            # no orbit reference (the cone, an operator the orbit model
            # lacks, floquet=False): the growth rates must be decisive
            rs = np.abs(np.array([r_lo[m], r_hi[m]], dtype=float)) / dt
            rl = np.abs(np.array([rl_lo[m], rl_hi[m]], dtype=float))
            if np.all(np.isfinite(rl)) and not np.any(rs >= _FLAT * np.min(rl)):
                resolved = False
                note = ((note + "; ") if note else "") + _UNRESOLVED
        n_meas = int(plan["meas"][m])
        out.append((int(j), CaseValidation(
            case=gcases[j], linear_boundary=kl, simulated_boundary=ks,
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
            rate_floquet=rf)))
    return out
