"""The inputs of a linearised plant: the task and user checked, every keyword
checked against its range, the derivation's coefficients at them, the
operator's arm terms and the cone's rotating-frame factors.

Part of :mod:`symbolic.plants` (its module docstring describes the canonical
model); the names are used there and re-exported.
"""

from __future__ import annotations

import math

import numpy as np

from models._checks import check_range, check_time

from .timing import structure_of

__all__ = []


_TASKS = ("rcm", "path")

_USERS = ("perfect", "human")

_KINDS = ("closed", "loop")

#: Results of :func:`_arm_terms` and of the timing structure
#: (:func:`symbolic.timing.structure_of`) already computed in this process,
#: by their arguments (Python floats only, with their signs: equal keys are
#: bitwise-equal inputs).  :func:`symbolic.plant_arrays` runs both on every
#: call with the same keywords (36 000 calls in a test run, most of them one
#: ``k_d`` at a time from a root search): 10 + 26 us of its 100-300 us.  A
#: call that raises stores nothing; the stored values are immutable (a
#: frozen Structure, a tuple of floats or None).
_MEMO_MAX = 4096
_ARM_MEMO = {}
_STRUCTURE_MEMO = {}


def _float_key(values):
    """``values`` and the sign of each (``-0.0`` is not ``0.0``) when every
    one is a Python float, else None (no memo)."""
    for v in values:
        if type(v) is not float:
            return None
    return values + tuple(math.copysign(1.0, v) for v in values)


def _remember(memo, key, value):
    if len(memo) >= _MEMO_MAX:
        memo.clear()
    memo[key] = value
    return value


def _as_task(task):
    """``"rcm"``/``"path"`` as they are, else the :class:`models.fixtures.Fixture`
    that ``task`` is or names (:func:`models.fixtures.registry.as_task`)."""
    if isinstance(task, str) and task in _TASKS:
        return task
    from models.fixtures.registry import as_task

    return as_task(task)


def _family(task):
    """The paper task whose units ``task`` takes (``"rcm"`` rotation,
    ``"path"`` translation)."""
    if isinstance(task, str):
        return task
    from models.fixtures.registry import unit_family

    return unit_family(task)


def _label(task):
    return task if isinstance(task, str) else f"fixture {task.name}"


def _derivation(task, user):
    """The numeric derivation of ``task``: the paper's two from
    :func:`symbolic.cache.numeric_derivation`, a fixture's from the generic
    derivation (:func:`symbolic.fixture_plants.fixture_derivation`)."""
    if isinstance(task, str):
        from .cache import numeric_derivation

        return numeric_derivation(task, user)
    from .fixture_plants import fixture_derivation

    return fixture_derivation(task, user)


def _moving_frame(task, user):
    """True when the loop carries the per-tick factors of a moving error
    frame: the cone (``rotating_frame``), or a fixture whose reference moves
    (a circle: turn ``c F T / R`` a tick)."""
    task = _as_task(task)
    if isinstance(task, str):
        # the paper's tasks: numeric_rotation_factor is None exactly when
        # rotating_frame(task, user).rotates is false (its definition); the
        # shipped or cached derivation holds it, so no sympy is imported or
        # run here (the sympy rotating frame took 0.5-1 s in a new process:
        # certify_box, the tick model, force and c scans paid it)
        return _derivation(task, user).rotation is not None
    der = _derivation(task, user)
    return der.rotation is not None or der.rotation_h is not None


def _check_task_user(task, user):
    if not isinstance(task, str):
        from models.fixtures import Fixture

        if not isinstance(task, Fixture):
            raise ValueError(f"task={task!r} is not one of {_TASKS} or a fixture")
    elif task not in _TASKS:
        raise ValueError(f"task={task!r} is not one of {_TASKS}")
    if user not in _USERS:
        raise ValueError(f"user={user!r} is not one of {_USERS}")


def _check_param(value, name, lo, hi, *, lo_open, hi_open, unit=""):
    """Validate a scalar or array parameter against ``lo``/``hi``."""
    return check_range(value, name, lo, hi, lo_open=lo_open, hi_open=hi_open,
                       unit=unit)


def _arm_terms(task, user, arm_mass, arm_damping, arm_stiffness, lever_arm,
               servo_period):
    """Validated arm impedance as the coefficients ``(c0, c1, c2)`` of
    ``f_a = -(c0 e[k] + c1 e[k-1] + c2 e[k-2])``, or None when it is off.

    ``f_a = -r^2 (M e'' + B e' + K e)`` with the backward differences of the
    simulator (``models.simulate``): ``c0 = r^2 (M/T^2 + B/T + K)``, ``c1 =
    -r^2 (2 M/T^2 + B/T)``, ``c2 = r^2 M/T^2``; ``r`` the lever arm on the
    cone (m), 1 on the path.
    """
    key = None
    if type(task) is str and type(user) is str:
        key = _float_key((arm_mass, arm_damping, arm_stiffness, lever_arm, servo_period))
        if key is not None:
            key = (task, user) + key
            try:
                return _ARM_MEMO[key]
            except KeyError:
                pass
    out = _arm_terms_checked(task, user, arm_mass, arm_damping, arm_stiffness,
                             lever_arm, servo_period)
    return out if key is None else _remember(_ARM_MEMO, key, out)


def _arm_terms_checked(task, user, arm_mass, arm_damping, arm_stiffness,
                       lever_arm, servo_period):
    """:func:`_arm_terms` without the memo."""
    _check_task_user(task, user)
    T = check_time(servo_period, "servo_period", positive=True)
    vals = {}
    for name, v, unit in (("arm_mass", arm_mass, "kg"),
                          ("arm_damping", arm_damping, "N s/m"),
                          ("arm_stiffness", arm_stiffness, "N/m"),
                          ("lever_arm", lever_arm, "m")):
        a = _check_param(v, name, 0.0, None, lo_open=(name == "lever_arm"),
                         hi_open=True, unit=unit)
        if a.ndim:
            raise ValueError(f"{name} must be a scalar (got shape {a.shape})")
        vals[name] = float(a)
    M, B, K = vals["arm_mass"], vals["arm_damping"], vals["arm_stiffness"]
    if not (M or B or K):
        return None
    if user != "human":
        raise ValueError(
            f"arm_mass={M:g}, arm_damping={B:g}, arm_stiffness={K:g} are not "
            f"allowed with user={user!r} (allowed: 0; the arm is the operator's, "
            f"use user='human')")
    r2 = vals["lever_arm"] ** 2 if _family(task) == "rcm" else 1.0
    return (r2 * (M / T**2 + B / T + K), -r2 * (2.0 * M / T**2 + B / T),
            r2 * M / T**2)


def _validate(task, user, c, c_tau, k_d, force, human_gain, error_scale,
              servo_period, servo_delay, sensor_period, sensor_latency,
              human_delay, arm=False):
    _check_task_user(task, user)
    fam = _family(task)
    unit_c = "m/(N s)" if fam == "path" else "rad/(N m s)"
    p = dict(
        c=_check_param(c, "c", 0.0, None, lo_open=True, hi_open=True,
                       unit=unit_c),
        c_tau=_check_param(c_tau, "c_tau", 0.0, 1.0, lo_open=False,
                           hi_open=False),
        k_d=_check_param(k_d, "k_d", 0.0, 1.0, lo_open=False, hi_open=True),
        force=_check_param(force, "force", 0.0, None, lo_open=True,
                           hi_open=True,
                           unit="N" if fam == "path" else "N m"),
        human_gain=_check_param(human_gain, "human_gain", 0.0, None,
                                lo_open=False, hi_open=True,
                                unit="N/m" if fam == "path" else "N m/rad"),
        error_scale=_check_param(error_scale, "error_scale", 0.0, None,
                                 lo_open=True, hi_open=True,
                                 unit="per m" if fam == "path" else "per rad"),
    )
    try:
        shape = np.broadcast_shapes(*(v.shape for v in p.values()))
    except ValueError as exc:
        shapes = ", ".join(f"{k} {v.shape}" for k, v in p.items())
        raise ValueError(f"parameter arrays do not broadcast: {shapes}") from exc
    st = _structure(servo_period, servo_delay, sensor_period, sensor_latency,
                    human_delay, arm)
    if user == "perfect":
        if np.any(p["human_gain"] != 0):
            raise ValueError(
                f"human_gain={float(np.max(p['human_gain'])):g} is not allowed "
                f"with user='perfect' (allowed: 0; the perfect user has no "
                f"corrective force, use user='human')"
            )
        if st.human_delay_ticks != 0:
            raise ValueError(
                f"human_delay={float(human_delay):g} s is not allowed with "
                f"user='perfect' (allowed: 0; use user='human')"
            )
    T = float(servo_period)
    dt = T if st.sensor_ticks == 1 else float(sensor_period)
    return p, shape, st, T, dt


def _structure(servo_period, servo_delay, sensor_period, sensor_latency,
               human_delay, arm):
    """:func:`symbolic.timing.structure_of` of the timing keywords, kept for
    Python-float keywords (``_STRUCTURE_MEMO``)."""
    key = None
    if type(arm) is bool:
        key = _float_key((servo_period, servo_delay, sensor_latency, human_delay)
                         + (() if sensor_period is None else (sensor_period,)))
        if key is not None:
            key = (arm, sensor_period is None) + key
            try:
                return _STRUCTURE_MEMO[key]
            except KeyError:
                pass
    st = structure_of(servo_period=servo_period, servo_delay=servo_delay,
                      sensor_period=sensor_period,
                      sensor_latency=sensor_latency, human_delay=human_delay,
                      arm=arm)
    return st if key is None else _remember(_STRUCTURE_MEMO, key, st)


def _rotation(task, user, p, shape, st, T):
    """Per-tick rotation factors from the lambdified derivation.

    Returns ``(km, kh)``: ``km`` of shape ``shape + (N,)``, the factor of
    the fixture's command formed at tick ``i`` of a frame (age
    ``d + L N + i``), and ``kh`` of shape ``shape``, the human's (age
    ``d``); ``(None, None)`` when the factors are identically 1 (path).
    """
    der = _derivation(task, user)
    fn = der.rotation
    if fn is None and isinstance(task, str):  # the path: no factor
        return None, None
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    args = [p[k][..., None] for k in ("c", "c_tau", "k_d", "force",
                                      "error_scale", "human_gain")]
    age = d + L * N + np.arange(N)
    if not isinstance(task, str):  # a fixture: its own factor for each term
        fh = der.rotation_h
        if fn is None and fh is None:
            return None, None
        km = np.ones(shape + (N,)) if fn is None else np.broadcast_to(
            np.asarray(fn(*args, T, age), dtype=float), shape + (N,))
        if user != "human":
            return km, None
        kh = np.ones(shape) if fh is None else np.broadcast_to(np.asarray(
            fh(*(a[..., 0] for a in args), T, float(d)), dtype=float), shape)
        return km, kh
    if fn is None:
        return None, None
    km = np.broadcast_to(np.asarray(fn(*args, T, age), dtype=float),
                         shape + (N,))
    if user != "human":
        return km, None
    kh = np.broadcast_to(np.asarray(fn(*args, T, np.array([d])),
                                    dtype=float)[..., 0], shape)
    return km, kh


#: Relative rounding of the per-tick gains as computed from the parameters,
#: in units of ``eps = 2u``: ``T a = -T s beta_m`` (``beta_m`` of the
#: derivation: three products, ``1 - c_tau`` and ``k_d - 1`` and a quotient;
#: 8 roundings, ``4 eps``), ``T h`` (``T K_h c c_tau`` times ``kappa_h``: 4,
#: ``2 eps``) and the arm's ``T beta_h kappa_h c_j`` (``c_j = r^2 (M/T^2 +
#: B/T + K)``: 11, ``5.5 eps``); each with one more ``eps``.
_GAIN_REL = dict(Ta=5, Th=3, arm=7)


def _rotation_error(task, p, shape, st, T, km, kh):
    r"""Absolute bounds on the rounding of the cone's rotation factors.

    The built-in cone's factor ``kappa(A) = 2 sin(x/2) cos(A x + x/2) / x``,
    ``x = F T c`` (the turn per tick), is evaluated from the parameters
    with the argument's rounding ``|d arg| <= 2 eps (A + 1/2) |x|`` (three
    roundings of ``x``, ``A x``, the sum), which no relative bound covers
    where ``cos`` is near zero (a large turn: ``kappa`` then has an
    unbounded relative error, audit6).  With ``|2 sin(x/2)/x| <= 1``, the
    sine's and the quotient's roundings (``<= 3 eps`` on that factor) and
    ``cos``'s own: ``|kappa_c - kappa| <= eps (2 (A + 1) |x| + 4 + |kappa|)``,
    taken twice.  Returns ``(dkm, dkh)`` shaped as ``km``, ``kh`` (``dkh``
    None without an operator), or ``(None, None)`` where the factors are
    exactly 1 (the path) or not the built-in formula (a fixture's
    quadrature: its error is not bounded here).
    """
    if km is None or not (isinstance(task, str) and task == "rcm"):
        return None, None
    eps = np.finfo(float).eps
    x = np.abs(p["force"] * T * p["c"])
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    age = d + L * N + np.arange(N)
    from .plant_lifted import _compact  # per distinct value (broadcast extents kept out)

    dkm = 2.0 * eps * (2.0 * (age + 1.0) * x[..., None] + 4.0 + np.abs(_compact(km)))
    dkh = None if kh is None else 2.0 * eps * (2.0 * (d + 1.0) * x + 4.0
                                               + np.abs(_compact(np.asarray(kh))))
    return np.broadcast_to(dkm, np.shape(km)), (None if dkh is None else
                                                np.broadcast_to(dkh, np.shape(kh)))


def _rotation_rel(task, user, design, fixtures=False):
    """The largest relative rounding bound of the built-in cone's rotation
    factors (:func:`_rotation_error` over ``|kappa|``) at the scalar
    ``design`` (a keyword dict of :func:`symbolic.plant_arrays`); 0 where
    there are none (the path), inf where a factor is 0.  A fixture's
    quadrature factors give 0, or with ``fixtures=True`` an estimate
    (:func:`_fixture_rotation_error`: not a bound)."""
    from .plants import _as_task

    if fixtures and not isinstance(_as_task(task), str):
        if getattr(_as_task(task), "m", 1) > 1:  # the m x m per-tick matrices
            return _coupled_rotation_rel(_as_task(task), user, dict(design))
        return _fixture_rotation_rel(_as_task(task), user, dict(design))

    task = _as_task(task)
    p, shp, st, T, _ = _validate_design(task, user, dict(design), 0.0)
    km, kh = _rotation(task, user, p, shp, st, T)
    dkm, dkh = _rotation_error(task, p, shp, st, T, km, kh)
    if dkm is None:
        return 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        q = [np.asarray(dkm) / np.abs(km)] + ([] if kh is None else
                                               [np.asarray(dkh) / np.abs(kh)])
        return _largest_rel(q)


def _validate_design(task, user, d, k_d):
    """:func:`_validate` of a keyword dict ``d`` of :func:`symbolic.plant_arrays`
    (the rotation checks' designs) at ``k_d``."""
    return _validate(
        task, user, d["c"], d["c_tau"], k_d, d["force"], d.get("human_gain", 0.0),
        d.get("error_scale", 1.0), float(d["servo_period"]), d.get("servo_delay", 0.0),
        d.get("sensor_period"), d.get("sensor_latency", 0.0), d.get("human_delay", 0.0))


def _largest_rel(q):
    """The largest of the relative bounds ``q`` (arrays), nan read as inf
    (a factor 0: no relative bound), 0 for none."""
    return max(float(np.max(np.where(np.isnan(x), np.inf, x), initial=0.0)) for x in q)


def _fixture_rotation_rel(fixture, user, d):
    """:func:`_rotation_rel` for a fixture's quadrature factors, an
    ESTIMATE (audit7).  The factor is the mean over a tick of the
    lambdified integrand at 24 Gauss-Legendre nodes (weights summing to
    one, :func:`symbolic.fixture_derive.fixture_rotation_factor`); its
    phase is the turn since the sample, ``(A + tau/T) x`` with ``x = c F
    sigma_rate T`` the frame's turn per tick, rounded like the cone's closed
    form's argument.  Taken as twice the cone's bound (the sum's own
    rounding): ``4 eps (2 (A + 1) |x| + 4 + |kappa|)``, which is the
    measured order (the cone fixture's ``kappa(10)`` at ``x = 10.02`` rad:
    computed 2.95e-16, exact -9.56e-17, error 3.9e-16 against the estimate
    2.0e-13); the integrand of another fixture is not analysed."""
    rate = getattr(fixture, "sigma_rate", None)
    if rate is None:
        return 0.0
    # the factor is a ratio of the integrand to its value at the sample,
    # independent of k_d, but 1 at k_d = 0 (no command): taken at 1/2 there
    kd = float(d.get("k_d", 0.0))
    p, shp, st, T, _ = _validate_design(fixture, user, d, kd if 0.0 < kd < 1.0 else 0.5)
    km, kh = _rotation(fixture, user, p, shp, st, T)
    if km is None:
        return 0.0
    eps = np.finfo(float).eps
    x = abs(float(p["force"]) * T * float(p["c"]) * float(rate))
    dd, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    age = dd + L * N + np.arange(N)
    km = np.asarray(km, dtype=float).reshape(-1)[:N]
    q = [4.0 * eps * (2.0 * (age + 1.0) * x + 4.0 + np.abs(km)) / np.abs(km)]
    if kh is not None:
        k = abs(float(np.asarray(kh).reshape(-1)[0]))
        q.append(np.array([4.0 * eps * (2.0 * (dd + 1.0) * x + 4.0 + k) / k]))
    with np.errstate(divide="ignore", invalid="ignore"):
        return _largest_rel(q)


def _coupled_rotation_rel(fixture, user, d):
    """:func:`_rotation_rel` for an ``m > 1`` fixture on a moving reference
    (the per-tick matrices ``bar B_m(A)``, ``bar B_h(A)`` of
    :func:`symbolic.fixture_derive.fixture_tick_matrices`: 24-node
    quadrature of the integrand turned by the frame since the sample), an
    ESTIMATE normwise (audit9), 0 where there are none (a static reference,
    ``transport=False`` or ``sigma`` given).

    The scalar one (:func:`_fixture_rotation_rel`) with the turn's
    derivative taken from the matrices themselves: the argument's rounding
    ``2 eps (A + 1/2) |x|`` times the rate ``|d kappa/d arg| = |d kappa/d
    A| / |x|`` is ``2 eps (A + 1/2) |d B/d A|`` (``x`` cancels), and the
    quadrature's sum rounds like the un-turned integrand ``|B|`` (the static
    matrix, :func:`symbolic.fixture_mimo.coefficient_model` with
    ``transport=False``): ``4 eps (2 (A + 1) |dB/dA| + 4 |B| + |bar B(A)|)
    / |bar B(A)|``, entries' largest magnitudes (``|dB/dA|`` by a central
    difference of step 1e-3 in the age).  A relative normwise error moves
    the loop's crossings by about itself: the turn enters ``bar B(A)`` as a
    rotation whose mean over a tick (``2 sin(x/2)/x``) vanishes only at a
    whole turn per tick, where this estimate is large; where one entry is
    near zero the others carry the loop (unlike the scalar ``kappa``).
    """
    if d.get("sigma") is not None or d.get("transport", True) is False:
        return 0.0
    from .fixture_mimo import _tick_matrices, coefficient_model

    tm = _tick_matrices(fixture, user)
    if tm is None:
        return 0.0
    kd = float(d.get("k_d", 0.0))
    kw = {k: v for k, v in d.items() if k not in ("k_d", "kind", "sigma", "transport")}
    kw["k_d"] = kd if 0.0 < kd < 1.0 else 0.5
    static = coefficient_model(fixture, user, **kw, transport=False)
    turned = coefficient_model(fixture, user, **kw)
    st, T, p = turned["st"], turned["T"], turned["p"]
    args = tuple(float(p[k]) for k in ("c", "c_tau", "k_d", "force", "error_scale",
                                         "human_gain"))
    dd, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    terms = [("m", float(dd + L * N + i), np.asarray(turned["Bm"])[..., i, :, :],
              np.asarray(static["Bm"])[..., 0, :, :]) for i in range(N)]
    if user == "human":
        terms.append(("h", float(dd), np.asarray(turned["Bh"]), np.asarray(static["Bh"])))
    eps = np.finfo(float).eps
    h = 1e-3
    worst = 0.0
    for term, age, B, B0 in terms:
        mag = float(np.max(np.abs(B), initial=0.0))
        if not mag > 0.0:
            if float(np.max(np.abs(B0), initial=0.0)) > 0.0:
                return math.inf
            continue
        dB = (np.asarray(tm(*args, T, age + h, term)) - np.asarray(tm(*args, T, age - h, term)))
        der = float(np.max(np.abs(dB))) / (2.0 * h)
        scale = float(np.max(np.abs(B0), initial=0.0))
        worst = max(worst, 4.0 * eps * (2.0 * (age + 1.0) * der + 4.0 * scale + mag) / mag)
    return worst


def _coefficients(task, user, p, shape):
    """Broadcast ``(beta_e, beta_m, beta_h)`` from the lambdified derivation."""
    fn = _derivation(task, user).coefficients
    out = fn(p["c"], p["c_tau"], p["k_d"], p["force"], p["error_scale"],
             p["human_gain"])
    return [np.broadcast_to(np.asarray(b, dtype=float), shape) for b in out]
