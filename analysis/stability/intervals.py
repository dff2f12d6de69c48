"""The stable sets of one design: :func:`stable_kd_intervals`, :func:`stable_intervals`.

A continuous parameter goes to :mod:`analysis.stability.continuous`; a delay
takes whole ticks or frames and is enumerated exactly (:func:`_delays`).
:data:`ARM_CAVEAT` is the note every result with an operator's arm carries.
"""

from __future__ import annotations

import math

import numpy as np

from models.params import paper_design

from .._common import _first_few
from .continuous import _check_bounds, _continuous
from .keywords import _DELAYS, _GRID_SIZE, SCAN_PARAMETERS, _design, _plant
from .results import StableSet

__all__ = ["stable_kd_intervals", "ARM_CAVEAT", "stable_intervals"]


def _delays(param, task, user, design, nominal, bounds):
    if param == "human_delay" and user == "perfect":
        raise ValueError("param='human_delay' cannot be scanned with user='perfect' "
                         "(allowed: user='human')")
    step = design.get(_DELAYS[param])
    if step is None:  # sensor_period None means servo_period
        step = design["servo_period"]
    step = float(step)
    if not step > 0:
        raise ValueError(f"{_DELAYS[param]}={step:g} is outside (0, inf) s")
    if bounds is None:
        bounds = (0.0, max(2.0 * nominal, 20.0 * step))
    try:
        lo, hi = float(bounds[0]), float(bounds[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"bounds={bounds!r} must be a pair (lo, hi) in s") from exc
    if not (0.0 <= lo <= hi and math.isfinite(hi)):
        raise ValueError(f"bounds={bounds!r} for {param} must satisfy 0 <= lo <= hi < inf (s)")
    ks = np.arange(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1)
    values, stable, dt, rel, radii, unproved = [], [], math.nan, [], [], []
    for k in ks:
        val = float(k) * step
        pa = _plant(task, user, design, **{param: val})
        values.append(val)
        rho, proved = _delay_verdict(task, user, design, param, val)
        stable.append(bool(rho < 1.0))
        radii.append(rho)
        if not proved:
            unproved.append(len(values) - 1)
        dt = pa.dt
        rel.append(_rotation_rel_at(task, user, design, {param: val}))
    pieces = []
    for i, (val, s) in enumerate(zip(values, stable)):
        if not s:
            continue
        if i > 0 and stable[i - 1]:
            pieces[-1] = (pieces[-1][0], val)
        else:
            pieces.append((val, val))
    worst = max(range(len(rel)), key=rel.__getitem__, default=None)
    certified, note = True, ""
    if unproved:
        # a verdict within rounding of rho = 1 (audit9): eigenvalues of the
        # matrix cannot tell the side; nothing proves it
        certified = False
        shown = _first_few(unproved, lambda i: f"{values[i]:.6g} s (rho {radii[i]:.17g})")
        note = (f"NOT certified: the verdict at {param} = {shown} is not proved "
                f"(a spectral radius within rounding of 1: no certified radius farther "
                f"than {_RHO_TOL_TEXT} from 1, no certified root count, no matrix "
                f"certificate); {'it is' if len(unproved) == 1 else 'they are'} taken "
                f"from the radius as computed")
    if worst is not None and rel[worst] > _ROTATION_ENUM_REL:
        # each delay's verdict is eigenvalues of plant_arrays' matrix, which
        # carries the cone's rotation factors as computed (audit7)
        certified = False
        note = (f"{note}; " if note else "") + (f"NOT certified: at {param} = {values[worst]:.6g} s the cone's rotation "
                f"factors are rounded to a relative {rel[worst]:.2g} ("
                f"{_turn_text(design, task)}), above {_ROTATION_ENUM_REL:g}: the verdicts "
                f"are those of the factors as computed")
    return StableSet(parameter=param, intervals=tuple(pieces), method="enumeration",
                     tolerance=0.0, bounds=(lo, hi), dt=dt,
                     design=dict(task=task, user=user, **design),
                     values=tuple(values), stable=tuple(stable), certified=certified,
                     note=note, rounding="bounded")


#: The tolerance of the proved per-delay verdicts, as text for the note.
_RHO_TOL_TEXT = "1e-9 max(1, rho)"


def _delay_verdict(task, user, design, param, value):
    """``(rho, proved)`` of the loop at one enumerated delay.

    The gain maps' design-point verdict (:func:`analysis.gainmap._design_point`):
    the one-cell certificate of the closed form
    (:func:`analysis.polypoint.point_verdict`: a certified radius farther than
    ``1e-9 max(1, rho)`` from 1), else the map's route on the cell (a
    certified radius, a certified zero count, the exact root at ``z = 1``,
    or eigenvalues with the power/Stein certificate of the matrix,
    :mod:`analysis.matrix_verdict`, for the matrix within ``1e-11`` of
    itself entrywise).  ``rho`` lies on the proved side of 1 when
    ``proved``; otherwise it is the route's radius (eigenvalues near 1),
    whose side is not proved.
    """
    from ..gainmap import _design_point
    from ..spectral import _resolve

    return _design_point(task, user, "auto", _resolve(task, user, {**design, param: value}))


#: An enumerated delay set (tolerance 0) is NOT certified where the cone's
#: rotation factors' relative rounding exceeds this (a tenth of the
#: continuous sets' boundary tolerance 1e-9; the paper's cone: 2.2e-15).
_ROTATION_ENUM_REL = 1e-10


def _rotates(task):
    """The built-in cone, or a fixture (name or instance) with a moving
    frame; a fixture's factors get an estimate, not a bound."""
    from models.fixtures.registry import as_task

    t = as_task(task)
    if isinstance(t, str):
        return t == "rcm"
    if getattr(t, "m", 1) > 1:  # per-tick matrices on a moving reference (audit9)
        from symbolic.fixture_derive import local_sigma_rate

        return local_sigma_rate(t) is not None
    return getattr(t, "sigma_rate", None) is not None


def _turn(design, task="rcm"):
    from models.fixtures.registry import as_task

    t = as_task(task)
    rate = 1.0 if isinstance(t, str) else float(getattr(t, "sigma_rate", 1.0) or 1.0)
    return (float(design["c"]) * float(design["force"]) * float(design["servo_period"])
            * rate)


def _turn_text(design, task):
    """Why the factors are rounded, in words (the notes)."""
    from models.fixtures.registry import as_task

    if getattr(as_task(task), "m", 1) > 1:
        return "the per-tick matrices of a moving frame, an estimate for a fixture"
    return (f"a large turn per tick: {_turn(design, task):.4g} rad"
            + ("" if task == "rcm" else ", an estimate for a fixture"))


def _rotation_rel_at(task, user, design, fill):
    """:func:`symbolic.plant_inputs._rotation_rel` at ``design`` with
    ``fill`` (the scanned parameter's value); 0 off the built-in cone."""
    if not _rotates(task):
        return 0.0
    from symbolic.plant_inputs import _rotation_rel

    # a fixture's quadrature factors: an estimate (_fixture_rotation_rel)
    return _rotation_rel(task, user, {**design, "k_d": 0.0, **fill}, fixtures=True)


def stable_kd_intervals(task, user, **params):
    """Every stable sub-interval of ``k_d`` in ``[0, 1)``.

    Parameters
    ----------
    task : {"rcm", "path"} or models.fixtures.Fixture
        Task of the paper (section IV cone, section V path), or a fixture
        (instance, built-in name or ``"module:attribute"``;
        :func:`symbolic.plant_arrays`), whose defaults are its family's.
    user : {"perfect", "human"}
        Autonomous mode or the operator model.
    **params
        The keywords of :func:`symbolic.closed_loop` except ``k_d`` (SI
        units: ``c`` m/(N s) or rad/(N m s), ``force`` N or N m, times in s,
        ``human_gain`` N/m or N m/rad, ``error_scale`` per m or per rad).
        Keywords not given take :func:`models.params.paper_design`.

    Returns
    -------
    StableSet
        ``.intervals``: the open pieces ``(lo, hi)`` of ``[0, 1)`` where the
        spectral radius of the (lifted) closed loop is < 1, exact to
        ``.tolerance`` = 1e-9 in ``k_d``; ``.method`` is
        ``"d-decomposition"``; ``.crossings``: every ``k_d`` in (0, 1) where
        a root is on the unit circle, with its frequency (rad/s).  What
        ``certified`` rests on (``.rounding == "eigenvalues"``): each piece's
        test point, each merged spurious break and each closed range end is
        PROVED on its side of ``rho = 1`` (the gain maps' design-point
        verdict, :func:`analysis.gainmap._design_point`; a point not proved
        makes the set NOT certified, named in ``.note``); the crossings
        themselves are floating-point eigenvalues of the pencil, polished and
        confirmed by brentq and seven spot checks a piece, NOT bounded: a
        crossing the pencil misses is caught only by those checks.

    Raises
    ------
    ValueError
        For invalid values (named by :func:`symbolic.plant_arrays`).
    TypeError
        For unknown keywords, or ``k_d``.

    Examples
    --------
    The cone, perfect user, one tick of servo delay: ``e[k+1] = e[k] - T a
    kappa e[k-1]`` is stable for ``T a kappa < 1``, i.e. ``g < 300 / kappa``,
    with the rotating error frame's ``kappa = (sin(2 alpha) - sin(alpha)) /
    alpha``, ``alpha = c F T`` (:func:`symbolic.rotation_factors`).

    >>> s = stable_kd_intervals("rcm", "perfect")
    >>> s.method, [(round(lo, 9), round(hi, 9)) for lo, hi in s.intervals]
    ('d-decomposition', [(0.0, 0.996677784)])
    >>> alpha = 5.0 * 0.2 / 300
    >>> g = 300 / ((math.sin(2 * alpha) - math.sin(alpha)) / alpha)
    >>> round(g / (1 + g), 9)
    0.996677784
    """
    from .. import robust

    if robust.is_box(params):  # a coupled fixture's box: analysis.coupled_box
        return _with_frozen_note(_with_arm_caveat(
            robust.robust_stable_kd(task, user, **params), params), task)
    design = _design(task, user, params, func="stable_kd_intervals",
                     exclude=("k_d",))
    return _with_frozen_note(_with_arm_caveat(_with_rotation_check(
        _continuous("k_d", task, user, design, 0.0, (0.0, 1.0), _GRID_SIZE, stacklevel=2),
        task, user, design), params), task)


def _with_rotation_check(result, task, user, design, fill=None):
    """``result`` NOT certified where the cone's rotation factors are rounded
    to more than a tenth of its tolerance relative (audit6): every route
    (the D-decomposition on ``plant_arrays``' matrices, the closed forms)
    takes the factors as computed, and a relative error ``delta`` of the
    loop gain moves a crossing in ``g`` by ``delta``; a fast turn per tick
    puts ``kappa`` near zero, where ``delta`` has no bound (its sign can be
    wrong: the set is then that of another loop)."""
    import dataclasses

    if not _rotates(task):
        return result
    try:
        rel = _rotation_rel_at(task, user, design, fill or {})
    except (KeyError, ValueError, TypeError) as exc:  # validated before: not expected
        # the check could not be evaluated: nothing bounds the factors' rounding
        rel, failed = math.inf, f"{type(exc).__name__}: {exc}"
    else:
        failed = ""
    if rel <= 0.1 * float(result.tolerance):
        return result
    who = "the cone's" if task == "rcm" else "the fixture's"
    why = (f"NOT certified: {who} rotation factors' rounding could not be bounded (the "
           f"check raised {failed}): the set is that of the factors as computed" if failed else
           f"NOT certified: {who} rotation factors are rounded to a relative "
           f"{rel:.2g} ({_turn_text(design, task)}), above a tenth of the tolerance {float(result.tolerance):g}: "
           f"the set is that of the factors as computed")
    # a result NOT certified for another reason keeps it, after this one (audit11)
    return dataclasses.replace(result, certified=False,
                               note=f"{why}; {result.note}" if result.note else why)


def _with_frozen_note(result, task):
    """``result`` with the frozen model's caveat first in its note for a
    curve whose linearisation varies along its reference
    (:func:`symbolic.fixture_derive.frozen_note`; audit3)."""
    import dataclasses

    from models.fixtures.registry import as_task

    fx = as_task(task)
    if isinstance(fx, str):
        return result
    from symbolic.fixture_derive import frozen_note

    text = frozen_note(fx)
    if not text:
        return result
    return dataclasses.replace(result, note=f"{text}; {result.note}" if result.note else text)


#: What "stable" means with the operator's arm (tests/test_arm_amplitude.py):
#: the linear model is exact for small errors, but the arm's inertial term
#: ``M r^2 / T^2`` drives the nonlinear law (eq. 11) into saturation early.
ARM_CAVEAT = (
    "with the operator's arm, stable means locally (linearised) stable: the "
    "region of errors that returns to the reference shrinks with the arm's mass "
    "(measured on the path with a tick-rate camera: about 1e-4 m at 1 kg, "
    "3e-4 to 1e-3 m at 0.5 kg; at larger errors eq. (11)'s direction turns "
    "towards the normal and renders the arm's force with up to the compliance "
    "c instead of c c_tau, where the arm's own loop is unstable); it assumes "
    "the arm of symbolic/DERIVATION.md section 7, which feels the motion up to "
    "the force sample (timing 'tick'); an arm that already feels the tick's new "
    "velocity (models.operators timing 'servo') is not covered and can be "
    "unstable where this says stable (path/human, camera every tick, 1 kg, "
    "50 N s/m, 100 N/m: "
    "k_d < 0.657 with 'tick', k_d < 0.5123 with 'servo')")


def _with_arm_caveat(result, params):
    """``result`` with :data:`ARM_CAVEAT` in its note when an arm is given."""
    import dataclasses

    arm = any(np.any(np.asarray(params.get(k, 0.0), dtype=object) != 0)
              for k in ("arm_mass", "arm_damping", "arm_stiffness"))
    if not arm:
        return result
    note = f"{result.note}; {ARM_CAVEAT}" if result.note else ARM_CAVEAT
    return dataclasses.replace(result, note=note)


def stable_intervals(param, task, user, *, bounds=None, grid_size=_GRID_SIZE,
                     **params):
    """Stable set in one scalar parameter with the others fixed.

    Parameters
    ----------
    param : str
        One of ``SCAN_PARAMETERS``: ``"k_d"``, ``"force"`` (N or N m),
        ``"c_tau"``, ``"human_gain"`` (N/m or N m/rad), ``"error_scale"``,
        ``"c"``; or a delay ``"servo_delay"``, ``"sensor_latency"``,
        ``"human_delay"`` (s, whole ticks / frames).
    task, user : str
        As for :func:`stable_kd_intervals`.
    bounds : (float, float), optional
        Scanned range.  Default: the admissible range of the parameter
        (``[0, 1)`` for ``k_d``, ``[0, 1]`` for ``c_tau``, ``(0, inf)`` for
        the gains); for delays ``[0, max(2 x paper value, 20 steps)]`` (s).
    grid_size : int, optional
        Points of the uncertified grid fallback (default 2001), uniform on
        the searched range (``bounds``, or ``[lo, lo + 100 x paper value]``
        when ``bounds`` is unbounded).
    **params
        The other keywords of :func:`symbolic.closed_loop` (``k_d``
        included unless scanned); defaults from
        :func:`models.params.paper_design`.

    Returns
    -------
    StableSet
        See :class:`StableSet`; ``.method`` says which method ran.

    Warns
    -----
    StabilityWarning
        When the closed loop is neither affine and rank one in ``param``
        nor covered by the cone's closed form (the lifted loop,
        ``sensor_period > servo_period``, with ``c``, ``c_tau`` or
        ``human_gain`` and a human) and the uncertified grid runs.

    Raises
    ------
    ValueError
        Unknown ``param``, bad ``bounds``, invalid model values.
    TypeError
        Unknown keywords, or ``param`` given as a keyword too.

    Examples
    --------
    Up to what force is the paper's cooperative path gain stable
    (autonomous model)?

    >>> s = stable_intervals("force", "path", "perfect", k_d=0.08)
    >>> s.method, [(round(lo, 4), round(hi, 4)) for lo, hi in s.intervals]
    ('d-decomposition', [(0.0, 5.4563)])

    The cone at ``k_d = 0.5``: ``z^2 - z + x``, ``x = sin 2a - sin a``,
    ``a = c F T``, stable for ``0 < x < 1``, repeating every ``2 pi/(c T)``:

    >>> s = stable_intervals("force", "rcm", "perfect", k_d=0.5)
    >>> s.method, s.certified, round(s.period, 4)
    ('rouche', True, 376.9911)
    >>> [(round(lo, 3), round(hi, 3)) for lo, hi in s.intervals]
    [(0.0, 62.832), (188.496, 209.81), (282.743, 314.159)]
    """
    if param not in SCAN_PARAMETERS:
        raise ValueError(f"param={param!r} is not one of {SCAN_PARAMETERS}")
    design = _design(task, user, params, func="stable_intervals", exclude=(param,))
    nominal = 0.0 if param == "k_d" else float(paper_design(task, user)[param])
    if param in _DELAYS:
        return _delays(param, task, user, design, nominal, bounds)
    if param == "human_gain" and user == "perfect":
        raise ValueError("param='human_gain' cannot be scanned with user='perfect' "
                         "(allowed: user='human')")
    bnds = _check_bounds(param, bounds)
    if isinstance(grid_size, bool) or int(grid_size) != grid_size or grid_size < 10:
        raise ValueError(f"grid_size={grid_size!r} is outside [10, inf) (an integer)")
    result = _continuous(param, task, user, design, nominal, bnds, int(grid_size),
                         stacklevel=2)
    if param in ("force", "c"):
        # the factors vary with the parameter: the Rouche scan's allowance
        # carries their rounding (analysis._paramscan._Family.rounding)
        return result
    # every other route takes the factors at the design as computed (audit7)
    return _with_rotation_check(result, task, user, design, {param: nominal})
