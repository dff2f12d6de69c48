r"""Coupled ``m x m`` fixtures in the scalar analyses (issue 14).

A fixture whose error components couple (a tube about a helix: its error
frame turns about the tangent, :mod:`symbolic.fixture_mimo`) has no scalar
loop: :func:`symbolic.plant_arrays` refuses it, naming it.  The analyses that
take ``task`` route such a fixture here instead, so that
:func:`analysis.stable_kd_intervals`, :func:`analysis.stable_intervals`,
:func:`analysis.margins`, :func:`analysis.kd_root_locus`,
:func:`analysis.loop_spectral_radius`, :func:`analysis.gain_map`,
:func:`analysis.recommend_kd`, the gate and the command lines take it with
the same keywords and result types:

* closed loop: :func:`symbolic.fixture_mimo.fixture_mimo_arrays`
  (``kind="closed"``; all states of the ``m`` components), whose spectral
  radius decides stability exactly as for a scalar loop;
* stable ``k_d`` set: the loop broken at the fixture's ``m`` error inputs is
  ``g L_1`` with ``g = k_d / (1 - k_d)`` (checked at a second ``k_d``), and
  :func:`analysis.mimo.mimo_gain_intervals` gives every interval of ``g``
  (a rank-``m`` family ``A - g B C``: certified crossings from a structured
  eigenvalue problem at every size, :mod:`analysis.mimo`);
* margins (:func:`coupled_margins`): the gain margin is the smallest of the
  *common* factor on ``g`` (all channels at once, from the exact set: the
  scalar meaning) and each channel's loop-at-a-time gain margin; the phase
  margin is the smallest of the loop-at-a-time ones (channel ``i`` broken,
  the others closed; :func:`analysis.mimo.mimo_margins`) and the common one
  (every channel rotated by the same angle at once,
  :func:`analysis.mimo_common.common_phase_margin`: the helix tube's is
  67.36 deg against 80.77 loop at a time); the delay margin is the smallest
  loop-at-a-time one, checked on the ``m x m`` closed loop with extra whole servo ticks
  (the frame turns during a real delay; where that loop is unstable below
  the loop-at-a-time figure, the unstable tick count caps it,
  :func:`_delay_ticks_check`); the disk
  margin is the multiloop balanced one (independent simultaneous
  perturbations of every channel, never larger than a loop-at-a-time disk
  margin; the only figure here that covers independent simultaneous
  perturbations, as ``checks["coupled_margins_note"]`` says).  Every
  channel's figures are in :attr:`Margins.mimo`, its JSON and the
  printouts.

Scalar parameters other than ``k_d`` are certified where the ``m x m``
closed loop is affine in them (:func:`coupled_param_intervals`:
``error_scale``, ``human_gain`` at the tick rate); the others (``force``,
``c``: they set the frame's turn rate) are scanned by the uncertified
eigenvalue grid, whose note says why (``NOT certified``); delays are
enumerated in whole ticks (exact).  Operator boxes (ranges) give the
intersection of the exact sets of sampled operators, NOT certified
(:mod:`analysis.coupled_box` says why: the operator and the gain enter the
``m x m`` loop with rank ``m``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["is_coupled", "closed_arrays", "unit_loop", "coupled_kd_intervals",
           "coupled_margins", "coupled_param_intervals", "refuse_box", "check_plant"]

_COUPLED = "couples the error components"


def is_coupled(task, user="perfect"):
    """True when ``task`` is a fixture whose linearised loop couples its
    ``m > 1`` error components (no scalar loop; its loop is ``m x m``).

    The paper's ``"rcm"`` and ``"path"`` and every ``m = 1`` fixture are not
    coupled.  The answer comes from the fixture's derivation (cached on the
    instance, so later calls cost a dictionary look-up).

    Examples
    --------
    >>> is_coupled("path"), is_coupled("point")
    (False, False)
    """
    if isinstance(task, str) and task in ("rcm", "path"):
        return False
    from models.fixtures.registry import as_task

    fx = as_task(task)
    if isinstance(fx, str) or getattr(fx, "m", 1) == 1:
        return False
    user = user if user in ("perfect", "human") else "perfect"
    memo = fx.__dict__.setdefault("_vfstab_coupled", {})
    if user not in memo:
        from symbolic.fixture_plants import fixture_derivation

        try:
            fixture_derivation(fx, user)
            memo[user] = False
        except ValueError as exc:
            if _COUPLED not in str(exc):
                raise
            memo[user] = True
    return memo[user]


def refuse_box(task, params, what):
    """ValueError for operator ranges on a coupled fixture (named)."""
    ranged = sorted(k for k, v in params.items() if isinstance(v, (tuple, list)))
    if ranged:
        from models.fixtures.registry import task_label

        raise ValueError(
            f"{what}: task={task_label(task)!r} is a coupled (m x m) fixture; operator "
            f"ranges {ranged} are not available for it (allowed: single values; the "
            "robust sets over operator boxes take scalar loops)")


def closed_arrays(task, user, **kw):
    """The closed ``m x m`` loop (``kind="closed"``) of a coupled fixture:
    :func:`symbolic.fixture_mimo.fixture_mimo_arrays` with the keywords of
    :func:`symbolic.plant_arrays` (arrays broadcast)."""
    from models.fixtures.registry import as_task
    from symbolic.fixture_mimo import fixture_mimo_arrays

    kw.pop("kind", None)
    return fixture_mimo_arrays(as_task(task), user, kind="closed", **kw)


def check_plant(task, user, **kw):
    """Build the plant once to validate ``kw`` (ValueError naming the
    keyword): :func:`symbolic.plant_arrays`, or for a coupled fixture its
    ``m x m`` loop (with operator ranges: at both corners of the box; returns
    None then)."""
    if is_coupled(task, user):
        ranges = {k: v for k, v in kw.items() if isinstance(v, (tuple, list))}
        if ranges:  # an operator box: the ranges, then both corners
            from .robust import split_box

            fixed, box = split_box(kw)
            for end in (0, 1):
                closed_arrays(task, user, **fixed, **{k: v[end] for k, v in box.items()})
            return None
        return closed_arrays(task, user, **kw)
    from symbolic.plants import plant_arrays

    return plant_arrays(task, user, **kw)


def _nonlinear_text(fx, kw, what, got, want):
    """The error of :func:`unit_loop`'s linearity check: the arguments that
    set the frame's turn per tick (``c``, ``force``, ``servo_period``), their
    values, the measured relative departure and the allowed one (audit11)."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(got - want) / np.abs(want)
    rel = float(np.max(np.where(np.abs(got - want) > 0, rel, 0.0), initial=0.0))
    args = ", ".join(f"{k}={kw[k]!r}" for k in ("c", "force", "servo_period")
                     if kw.get(k) is not None)
    turn = ""
    try:
        from symbolic.fixture_derive import local_sigma_rate

        rate = local_sigma_rate(fx)
        if rate is not None:
            x = (float(kw["c"]) * float(kw["force"]) * float(kw["servo_period"])
                 * float(np.max(np.abs(np.atleast_1d(rate)))))
            turn = (f"; the frame turns by c F T sigma_rate = {x:.10g} rad a tick "
                    f"({x / (2 * np.pi):.10g} turns)")
    except (KeyError, TypeError, ValueError):  # pragma: no cover - validated before
        pass
    return (f"fixture {fx.name!r}: {what} (relative departure {rel:.3g}, allowed "
            f"<= 1e-12) at {args}{turn}; allowed: c, force and servo_period at which "
            f"the derivation's per-tick matrices are linear in g to 1e-12 (near a "
            f"whole turn a tick their rounding is not: a smaller or larger c F T)")


def unit_loop(task, user, design):
    """``(A, B, C, D, dt)`` of ``L_1``: the loop at ``g = 1`` (``k_d = 1/2``)
    broken at the ``m`` error inputs, with ``L(k_d) = g L_1`` checked at
    ``k_d = 0.2`` (the derivation's linearity in ``g``)."""
    from models.fixtures.registry import as_task
    from symbolic.fixture_mimo import fixture_mimo_arrays

    fx = as_task(task)
    kw = {k: v for k, v in design.items() if k not in ("k_d", "kind")}
    ranged = sorted(k for k, v in kw.items() if v is not None and np.ndim(v) > 0)
    if ranged:
        raise ValueError(f"task={fx.name!r}: a coupled fixture's k_d set needs scalar "
                         f"parameters ({', '.join(f'{k}={kw[k]!r}' for k in ranged)} "
                         "given; ranges are taken by arm_mass, arm_damping, "
                         "arm_stiffness, human_gain and human_delay only)")
    pa1 = fixture_mimo_arrays(fx, user, kind="loop", k_d=0.5, **kw)
    pa2 = fixture_mimo_arrays(fx, user, kind="loop", k_d=0.2, **kw)
    if pa1.A.ndim != 2:
        raise ValueError(f"task={fx.name!r}: a coupled fixture's k_d set needs scalar "
                         f"parameters (got arrays of shape {pa1.A.shape[:-2]})")
    for name in ("A", "C"):
        if not np.allclose(getattr(pa2, name), getattr(pa1, name), rtol=1e-12, atol=0):
            raise ValueError(_nonlinear_text(fx, kw, f"the loop's {name} depends on k_d",
                                             getattr(pa2, name), getattr(pa1, name)))
    if not np.allclose(pa2.B, 0.25 * pa1.B, rtol=1e-12, atol=1e-300):
        raise ValueError(_nonlinear_text(fx, kw, "the loop is not linear in g: its B at "
                                         "k_d = 0.2 is not 1/4 of that at k_d = 0.5",
                                         pa2.B, 0.25 * pa1.B))
    return pa1.A, pa1.B, pa1.C, pa1.D, pa1.dt


def _kept_unit_loop(task, user, design):
    """:func:`unit_loop`, kept within a design scope (:func:`analysis._memo.
    shared_on`: the same fixture object and the same design); the callers get
    copies of the kept arrays."""
    from ._memo import shared_on

    A, B, C, D, dt = shared_on(unit_loop, task, user, design)
    return A.copy(), B.copy(), C.copy(), D.copy(), dt


def _closed_radius(task, user, k_d, design):
    """``(spectral radius, dt)`` of the closed ``m x m`` loop at one ``k_d``
    (``design``: every other plant keyword)."""
    from ._common import _spectral_radius

    pa = closed_arrays(task, user, k_d=np.array([k_d]), **design)
    return float(_spectral_radius(pa.A)[0]), pa.dt


def _kept_radius(task, user, k_d, design):
    """:func:`_closed_radius`'s radius, kept within a design scope: a design
    search asks for the margins of one design at many ``k_d``, and each asks
    for the radius at the set's end and at extra servo ticks again."""
    from ._memo import shared_on

    return shared_on(_closed_radius, task, user, k_d, design)[0]


def _unit_loop_margins(task, user, design, g):
    """:func:`analysis.mimo.mimo_margins` of ``g L_1`` (:func:`unit_loop`)."""
    from .mimo import mimo_margins

    A, B, C, D, dt = _kept_unit_loop(task, user, design)
    return mimo_margins((A, g * B, C, D, dt))


def _kept_margins(task, user, design, g):
    """:func:`_unit_loop_margins`, kept within a design scope (a design
    search asks for the margins at one ``k_d`` and force more than once);
    the caller gets a deep copy of the kept result."""
    import copy

    from ._memo import shared_on

    return copy.deepcopy(shared_on(_unit_loop_margins, task, user, design, g))


def _to_kd(g):
    return 1.0 if math.isinf(g) else g / (1.0 + g)


def _to_g(kd):
    return math.inf if kd >= 1.0 else kd / (1.0 - kd)


def coupled_kd_intervals(task, user, design, bounds=(0.0, 1.0)):
    """Every stable interval of ``k_d`` in ``bounds`` of a coupled fixture.

    Parameters
    ----------
    task : models.fixtures.Fixture or str
    user : {"perfect", "human"}
    design : dict
        Every plant keyword but ``k_d`` (the filled design).
    bounds : (float, float)
        Range of ``k_d`` in ``[0, 1]``.

    Returns
    -------
    analysis.stability.StableSet
        ``parameter = "k_d"``; the method and certification of
        :func:`analysis.mimo.mimo_gain_intervals` on ``g L_1``.
    """
    from .mimo import mimo_gain_intervals

    A, B, C, D, dt = _kept_unit_loop(task, user, design)
    lo, hi = float(bounds[0]), float(bounds[1])
    st = mimo_gain_intervals((A, B, C, D, dt), bounds=(_to_g(lo), _to_g(hi)))
    # a candidate of the structured problem within rounding of the range's
    # low end (k_d = 0: the open loop's neutral error, a root at z = 1) is
    # that end: the sub-interval below 1e-12 it cuts off is not resolved
    intervals = tuple((lo if 0.0 < _to_kd(a) - lo < 1e-12 else _to_kd(a), _to_kd(b))
                      for a, b in st.intervals)
    crossings = tuple(dataclasses.replace(x, value=_to_kd(x.value)) for x in st.crossings)
    m = B.shape[1]
    note = (st.note + f"; coupled fixture: the m x m loop (m = {m}, {A.shape[0]} states) "
            "g L_1, g = k_d / (1 - k_d) (checked)")
    return dataclasses.replace(
        st, parameter="k_d", intervals=intervals, crossings=crossings, bounds=(lo, hi),
        design=dict(task=task, user=user, **design), note=note)


def coupled_margins(task, user, design, *, python_control="auto"):
    """:class:`analysis.margins.Margins` of a coupled fixture at ``design["k_d"]``.

    Parameters
    ----------
    task : models.fixtures.Fixture or str
    user : {"perfect", "human"}
    design : dict
        Every plant keyword, ``k_d`` included (scalars).
    python_control : {"auto", True, False}
        Accepted for the signature of :func:`analysis.margins`;
        python-control's margins are SISO and are not run (said in
        ``control["skipped"]``).

    Returns
    -------
    analysis.margins.Margins
        Module docstring: ``gain_margin`` the smallest of the common factor
        (exact set) and the loop-at-a-time ones, ``phase_margin_deg`` the
        smallest of the loop-at-a-time ones and the common one,
        ``delay_margin_s`` the smallest loop-at-a-time one (checked with
        extra servo ticks), ``checks["coupled_margins_note"]`` what they do
        not cover (independent simultaneous perturbations),
        ``disk_margin`` the multiloop one; ``mimo`` the
        :class:`analysis.mimo.MimoMargins` (per channel); ``checks``
        the common factor, the per-channel figures and the eigenvalue
        residuals.  ``verified`` (stable and inside a certified piece) as
        for a scalar loop.
    """
    from ._memo import shared_on
    from .margins import Margins, _crossing_frequency

    design = dict(design)
    k_d = float(design.pop("k_d"))
    g = _to_g(k_d)
    # inside a design scope (a design search: many k_d of one design) the
    # radius, the k_d set and the unit loop are kept (analysis._memo); the
    # set is only read here
    rho, dt = shared_on(_closed_radius, task, user, k_d, design)
    stable = rho < 1.0
    sset = shared_on(coupled_kd_intervals, task, user, design)
    piece = sset.piece(k_d) if sset.certified else None
    ctrl = dict(skipped="coupled m x m loop: python-control's stability_margins is SISO "
                        "(the loop-at-a-time figures are analysis.loops.loop_margins, "
                        "eigenvalue-checked)")
    checks = {"stable_set_certified": bool(sset.certified),
              "stable_set_method": sset.method}
    if piece is not None and sset.proved_piece(k_d) is None:  # Margins.proved False
        checks["within_end_tolerance"] = float(sset.tolerance)
    none = dict(gain_margin=None, lower_gain_margin=None, phase_margin_deg=None,
                delay_margin_s=None, delay_margin_samples=None, disk_margin=None,
                disk_gain_margin=None, disk_phase_margin_deg=None)
    base = dict(stable=stable, spectral_radius=rho, k_d=k_d, dt=dt, control=ctrl,
                kd_min=piece[0] if piece else None, kd_max=piece[1] if piece else None)
    if not stable or piece is None or g == 0.0:
        if stable and g == 0.0:  # L = 0: nothing to lose
            none = dict(gain_margin=math.inf, lower_gain_margin=None,
                        phase_margin_deg=math.inf, delay_margin_s=math.inf,
                        delay_margin_samples=None, disk_margin=2.0,
                        disk_gain_margin=math.inf, disk_phase_margin_deg=90.0)
        return Margins(phase_crossover_frequency=math.nan, crossover_frequency=math.nan,
                       checks=checks, **base, **none)
    mm = _kept_margins(task, user, design, g)
    kd_min, kd_max = piece
    g_hi = _to_g(kd_max)
    common = g_hi / g
    lgm = _to_g(kd_min) / g if kd_min > 0 else None
    lat_gm = [x.gain_margin for x in mm.loop_at_a_time]
    gm = min([common] + [x for x in lat_gm if x is not None])
    wpc = _crossing_frequency(sset, kd_max)
    if math.isfinite(common):
        r_hi = _kept_radius(task, user, kd_max, design)
        checks["common_gain_margin_rho_minus_1"] = r_hi - 1.0
    chans = mm.loop_at_a_time
    i_pm = int(np.argmin([x.phase_margin_deg for x in chans]))
    i_dm = int(np.argmin([x.delay_margin_s for x in chans]))
    checks.update(
        common_gain_margin=common,
        loop_at_a_time_gain_margins=lat_gm,
        loop_at_a_time_phase_margins_deg=[x.phase_margin_deg for x in chans],
        loop_at_a_time_delay_margins_s=[x.delay_margin_s for x in chans],
        loop_at_a_time_disk_margins=[x.alpha for x in mm.loop_at_a_time_disk],
        phase_margin_channel=i_pm, delay_margin_channel=i_dm,
        gain_margin_from="all channels together (exact set)" if gm == common else
        f"channel {int(np.argmin([x if x is not None else math.inf for x in lat_gm]))} "
        "loop at a time")
    disk = mm.disk
    # a phase lag common to every channel can destabilise at a smaller angle
    # than any one channel's (audit3: the helix tube, 67.36 deg against 80.77
    # loop at a time): the phase margin is the smaller of the two
    cm = mm.common
    pm, w_pm = mm.phase_margin_deg, chans[i_pm].crossover_frequency
    if cm.phase_margin_deg is not None and not cm.phase_margin_deg >= pm:
        pm, w_pm = cm.phase_margin_deg, cm.frequency
    checks.update(
        common_phase_margin_deg=cm.phase_margin_deg,
        common_phase_margin_frequency=cm.frequency,
        common_phase_margin_certified=cm.certified,
        common_delay_margin_s_error_frame=cm.delay_margin_s,
        phase_margin_from=("all channels rotated together (common phase)"
                           if pm == cm.phase_margin_deg else
                           f"channel {i_pm} loop at a time"),
        coupled_margins_note=COUPLED_MARGINS_NOTE
        + ("" if cm.certified else "; the common phase margin is NOT certified ("
           + cm.note + ")"))
    dm = _delay_ticks_check(task, user, design, k_d, mm.delay_margin_s, checks)
    return Margins(gain_margin=gm, lower_gain_margin=lgm, phase_crossover_frequency=wpc,
                   phase_margin_deg=pm,
                   crossover_frequency=w_pm,
                   delay_margin_s=dm, delay_margin_samples=None,
                   disk_margin=disk.alpha,
                   disk_gain_margin=disk.gain_margin[1] if disk.gain_margin else None,
                   disk_phase_margin_deg=disk.phase_margin_deg, checks=checks,
                   mimo=mm, **base)


#: What a coupled fixture's margins cover (``Margins.checks["coupled_margins_note"]``,
#: the JSON and the printouts).
COUPLED_MARGINS_NOTE = (
    "coupled m x m loop: the gain margin is the smallest of the common factor on every "
    "channel (exact k_d set) and each channel's loop-at-a-time one; the phase margin "
    "the smallest of each channel's loop-at-a-time one (the others closed) and the "
    "common one (every channel rotated by the same angle at once, "
    "analysis.mimo_common); the delay margin the loop-at-a-time one checked on the "
    "m x m model with extra whole servo ticks (the frame turns during the delay); "
    "none of them covers independent simultaneous perturbations of the channels (a "
    "different phase or gain on each at once): only the multiloop disk margin does")


def _delay_ticks_check(task, user, design, k_d, dm, checks):
    """The loop-at-a-time delay margin ``dm`` (s) checked on the ``m x m``
    closed loop with extra whole servo ticks of delay, the frame's turn
    during the delay included (``servo_delay`` of the model).

    The loop-at-a-time figure delays one channel of the loop broken in the
    error frame; a real delay holds every channel's correction while the
    frame turns under it, which that loop does not see (audit2: the helix
    tube at its default design, loop-at-a-time 0.1999 s, is unstable with
    49 extra ticks, 0.1633 s, as the straight line it is a parallel-transported
    copy of).  The largest whole tick count below ``dm`` is checked by
    eigenvalues; where the loop is unstable there, the first unstable count
    next to a stable one, found by bisection from the design, caps the figure, which is
    then that counterexample's delay (an upper bound of the margin, the whole
    ticks below it stable by eigenvalues, between whole ticks nothing is
    claimed).  Recorded in ``checks``.  Returns the delay margin (s).
    """
    if dm is None or not math.isfinite(dm) or dm <= 0:
        return dm
    T = float(design["servo_period"])
    base = float(design.get("servo_delay", 0.0))
    cache = {}

    def rho(k):
        if k not in cache:
            cache[k] = _kept_radius(task, user, k_d, dict(design, servo_delay=base + k * T))
        return cache[k]
    k = max(0, math.ceil(dm / T - 1e-9) - 1)  # the last whole tick count below dm
    try:
        if rho(k) < 1.0:
            checks["delay_ticks_method"] = (
                f"eigenvalues of the m x m closed loop with {k} extra servo ticks (the "
                "largest below the loop-at-a-time delay margin): stable")
            checks["delay_ticks_rho_at_k"] = rho(k)
            return dm
        lo, hi = 0, k
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    except ValueError as exc:  # a delay line over the model's bound
        checks["delay_ticks_method"] = f"not checked ({exc})"
        return dm
    checks["delay_ticks_method"] = (
        f"eigenvalues of the m x m closed loop with extra servo ticks (the frame turns "
        f"during the delay): unstable at {hi} ticks ({hi * T:.6g} s; radius "
        f"{rho(hi):.9g}), stable at {lo}; the loop-at-a-time figure {dm:.6g} s (one "
        "channel delayed in the error frame) is not a delay margin of this loop, the "
        "delay margin is capped at the counterexample's delay")
    try:  # the servo delay also delays the operator arm's own loop
        off = _kept_radius(task, user, 0.0, dict(design, servo_delay=base + hi * T))
    except ValueError:
        off = math.nan
    if off >= 1.0:
        checks["delay_ticks_method"] += (
            f"; with the fixture off (k_d = 0) the loop is unstable at {hi} ticks too "
            f"(radius {off:.9g}): the extra servo delay destabilises the loop the "
            "fixture is not part of (the operator's arm on the admittance), not the "
            "fixture's loop")
        checks["delay_ticks_unstable_without_fixture"] = True
    checks["delay_ticks_unstable"] = hi
    checks["delay_ticks_stable"] = lo
    checks["loop_at_a_time_delay_margin_s_min"] = dm
    return hi * T


#: Largest structured eigenvalue problem (size ``2 n r + 2 r^2``) of a
#: non-``k_d`` scan (:func:`coupled_param_intervals`): the helix tube with
#: the operator, ``human_gain`` lifted (rank 20, 94 states, size 4560) took
#: 101 s against 31 s for the 2001-point grid.
_PARAM_WORK = 1200


def coupled_param_intervals(task, user, design, param, bounds, nominal):
    """The stable set of a coupled fixture in a parameter other than
    ``k_d``, certified where the ``m x m`` closed loop is affine in it.

    The closed loop ``A(x)`` (:func:`closed_arrays`) is checked to be
    affine in ``x = param`` (four values, relative 1e-10) and its slope
    ``D`` of rank ``r`` (singular values, relative 1e-10; ``m`` for the error
    scale, which scales the fixture's ``m`` error readings) within the work
    bound :data:`_PARAM_WORK`;
    then ``A(x) = A_0 + x U V'`` and :func:`analysis.mimo.mimo_gain_intervals`
    gives every interval of ``x`` (the rank-``r`` family: Kronecker or
    structured, certified), each piece and each end confirmed on the closed
    loop itself (eigenvalues at the midpoints and one tolerance either side
    of every end).  ``error_scale`` always passes (it scales the output
    row) and ``human_gain`` at the tick rate (rank ``m``); lifted, ``human_gain``
    is affine too with the paper's 0.15 s delay but of rank 20 (over the work
    bound: the grid); ``force`` and ``c`` are not affine (they set the
    frame's turn rate, which enters the per-tick matrices nonlinearly).

    Returns
    -------
    StableSet or None, str
        The certified set, or None and the reason (the caller's uncertified
        grid carries it).
    """
    from ._common import _spectral_radius
    from .mimo import mimo_gain_intervals

    scale = nominal if nominal > 0 else 1.0
    xs = np.array([0.5, 1.0, 1.7, 0.2]) * scale
    try:
        pa = closed_arrays(task, user, **{**design, param: xs})
    except ValueError as exc:
        return None, f"the closed loop cannot be formed at {param} = {xs.tolist()} ({exc})"
    A = pa.A
    if A.ndim != 3:
        return None, f"{param} does not vary the closed loop"
    D = (A[1] - A[0]) / (xs[1] - xs[0])
    big = max(float(np.abs(A).max()), 1e-300)
    for i in (2, 3):
        mis = float(np.abs(A[i] - A[0] - (xs[i] - xs[0]) * D).max()) / big
        if not mis <= 1e-10:
            return None, (f"the m x m closed loop is not affine in {param} (relative "
                          f"misfit {mis:.2g} at {param} = {xs[i]:.6g})")
    U, S, Vt = np.linalg.svd(D)
    r = int(np.sum(S > 1e-10 * max(S[0], 1e-300))) if S.size else 0
    if r == 0:
        return None, f"the closed loop does not depend on {param}"
    n = A.shape[-1]
    if n > 24 and 2 * n * r + 2 * r * r > _PARAM_WORK:
        return None, (f"the slope in {param} has rank {r}: the structured eigenvalue "
                      f"problem of the rank-{r} family ({n} states) has size "
                      f"{2 * n * r + 2 * r * r}, over the work bound {_PARAM_WORK} (about "
                      "100 s at size 4560)")
    U, S, Vt = U[:, :r], S[:r], Vt[:r]
    A0 = A[0] - xs[0] * D
    lo, hi = float(bounds[0]), float(bounds[1])
    st = mimo_gain_intervals((A0, -U * S, Vt, np.zeros((r, r)), pa.dt), bounds=(lo, hi))
    if not st.certified:
        return None, f"the rank-{r} family's set is not certified ({st.note})"
    # the pieces on the closed loop itself (the factorisation's rounding)
    tol = 1e-9 * max(1.0, scale)
    pts, want = [], []
    for a, b in st.intervals:
        mid = 0.5 * (a + b) if math.isfinite(b) else 2.0 * a + scale
        pts.append(mid)
        want.append(True)
        for end, inside in ((a, a + tol), (b, b - tol)):
            if lo < end < hi and math.isfinite(end):
                pts += [inside, 2 * end - inside]
                want += [True, False]
    pts = np.asarray(pts)
    ok = pts > 0
    rho = np.full(pts.size, np.nan)
    if np.any(ok):
        rho[ok] = _spectral_radius(closed_arrays(task, user, **{**design,
                                                                 param: pts[ok]}).A)
    bad = [(float(x), float(r_)) for x, r_, w, o in zip(pts, rho, want, ok)
           if o and ((r_ >= 1.0) if w else (r_ <= 1.0))]
    if bad:
        return None, (f"the rank-{r} family's pieces disagree with the closed loop's "
                      f"eigenvalues at {param} = {bad[0][0]:.10g} (radius {bad[0][1]:.10g})")
    note = (f"certified: the m x m closed loop is affine in {param} with a slope of rank "
            f"{r} (checked at 4 values to 1e-10), A(x) = A_0 + x U V'; " + st.note
            + "; every piece and end confirmed on the closed loop's eigenvalues")
    return dataclasses.replace(st, parameter=param, design=dict(task=task, user=user,
                                                                 **design),
                               note=note), ""
