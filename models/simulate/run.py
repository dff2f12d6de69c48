"""The simulator's entry point, :func:`simulate`: input checks, the batch,
the random streams, the choice of tick loop and the result (the package
docstring, :mod:`models.simulate`, describes the model)."""

from __future__ import annotations

import math

import numpy as np

from .._checks import MAX_DELAY_TICKS, check_int, check_range, check_time
from ..params import TASKS, USERS, paper_design
from ..controller import Controller
from ..robot import Robot, whole_multiple
from ..sensors import Sensor
from ..tasks import LinePath, RcmCone, SinePath
from ..users import HumanModel
from .cone import _run_rcm_canonical, cone_loop_applies
from .core import _run_path
from .fast import _run_path_frames
from .line import _run_line_true, line_loop_applies
from .rcmloop import _run_rcm
from .results import SimulationResult, _metrics

__all__ = ["simulate", "CANONICAL_KEYWORDS", "DIVERGENCE_BOUND", "MAX_TICKS", "MAX_STEP",
           "MAX_MAGNITUDE"]

#: Longest run, in servo ticks: 4.6 h of motion at the paper's 300 Hz,
#: longer than any session of a cooperative task (the paper's trials take
#: seconds to a minute).  One member costs 0.2-0.7 ms a tick (measured on 2
#: cores at load 13: path/human 0.23 ms, the cone 0.66-0.73 ms), so a run at
#: the limit is at most about an hour; the recorded arrays are ~80 bytes a
#: record and member.  ``servo_period=1e-9`` (2e10 ticks, 338 GiB),
#: ``revolutions=1e9`` (20.6 TiB), ``duration=1e300`` and a push so weak
#: that the path takes 1e300 s (``force=1e-300``) are refused up front,
#: naming the keyword.
MAX_TICKS = 5_000_000

#: Largest motion along the reference in one servo tick, ``c F T`` (m on the
#: path, rad on the cone): a metre a tick leaves the paper's sine path
#: (tens of millimetres long) in one tick, a radian a tick is a sixth of a
#: revolution between two encoder readings, so nothing of the fixture is
#: simulated beyond it; near ``force=1e300`` the closest-point search
#: overflows (``OverflowError``).  The paper's designs move 27 um (path) and
#: 3.3 mrad (cone) a tick.
MAX_STEP = 1.0

#: Largest measured error (error units) at the divergence bound: the law of
#: eq. (11) squares it in ``||u||`` and the projection, and ``1e150**2`` is
#: still far from the float range (1.8e308).
MAX_MAGNITUDE = 1e150

#: The canonical keywords shared by every model and command line.
CANONICAL_KEYWORDS = ("c", "c_tau", "k_d", "force", "servo_period",
                      "servo_delay", "sensor_period", "sensor_latency",
                      "human_gain", "human_delay", "error_scale")

#: Default divergence bounds: path (m), cone (rad).
DIVERGENCE_BOUND = {"path": 5e-3, "rcm": 0.25}

_BATCH = ("c", "c_tau", "k_d", "force", "human_gain")
_REVOLUTIONS_DEFAULT = 3.0

# The common configurations - the perfect user or an operator who sees the
# display (the benchmark, the paper's tables), no velocity lag, records at
# frame ticks - run through _run_path_frames: one camera frame of N ticks per
# loop pass (the operator's law over two frames), on preallocated buffers
# (out= arguments, no temporaries in the law), with exactly the elementwise
# operations of _run_path in the same order, so that the results are bitwise
# those of the generic loop (tests compare the two).  An operator who sees the
# true error, or has arm impedance, needs the true closest point every tick
# and stays in the generic loop.  Set _FAST_PATH to False to force it.
_FAST_PATH = True

# The canonical cone (exact rotation hold, encoders every tick, no noise, lag
# or controller dynamics; the perfect user or the canonical operator) runs
# through models.simulate.cone._run_rcm_canonical: the generic loop's model
# with its 3x3 products written out (states equal to rounding, 1e-12 in the
# tests).  Set _FAST_CONE to False to force the generic loop.
_FAST_CONE = True

# The straight path with the canonical operator (the true error seen, a human
# delay of at least a frame) runs through models.simulate.line._run_line_true:
# a frame of ticks per pass, bitwise the generic loop.  Set _FAST_LINE to
# False to force the generic loop.
_FAST_LINE = True


def _frame_loop_applies(user, human, robot, stride, N):
    """True when the path run goes through the frame loop
    (:func:`models.simulate.fast._run_path_frames`): ``_FAST_PATH`` set, an
    operator who neither sees the true error nor has arm impedance, no
    velocity lag, records at camera frames."""
    need_true = user == "human" and (human.sees == "true" or human.has_arm)
    return (_FAST_PATH and not need_true and robot.lag_alpha == 1.0
            and stride % N == 0)


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------
def _real_array(value, name):
    if isinstance(value, (bool, np.bool_, str)):
        raise ValueError(f"{name}={value!r} must be a real number or array")
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}={value!r} must be a real number or array") from exc
    if a.dtype == object:
        raise ValueError(f"{name}={value!r} must be a real number or array")
    return a


def _check_range(value, name, lo, hi, *, lo_open, hi_open, unit=""):
    return check_range(_real_array(value, name), name, lo, hi, lo_open=lo_open,
                       hi_open=hi_open, unit=unit)


def _check_seed(seed):
    a = np.asarray(seed)
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer)
                               or (np.issubdtype(a.dtype, np.floating)
                                   and np.all(np.isfinite(a))
                                   and np.all(a == np.round(a)))):
        raise ValueError(f"seed={seed!r} must be a non-negative integer or "
                         f"array of integers")
    a = a.astype(np.int64)
    if np.any(a < 0):
        raise ValueError(f"seed={int(a.min())} is outside [0, inf)")
    return a


#: Unit of the error-like scalars (noise, resolution, divergence bound).
_UNIT = {"path": "m", "rcm": "rad"}


def _scalar_time(value, name, *, positive, unit="s"):
    return check_time(value, name, positive=positive, unit=unit)


def simulate(task, user, *, c=None, c_tau=None, k_d=None, force=None,
             servo_period=None, servo_delay=None, sensor_period=None,
             sensor_latency=None, human_gain=None, human_delay=None,
             error_scale=None, path=None, cone=None, initial_error=0.0,
             duration=None, revolutions=None, seed=0, human=None,
             velocity_lag=0.0, joint_hold=None, sensor_noise=0.0,
             sensor_resolution=0.0, canonical=False, divergence_bound=None,
             record_stride=None, max_duration=None, progress=None,
             force_filter_hz=None, virtual_mass=0.0,
             velocity_bandwidth_hz=None, operator=None):
    """Simulate the RCM cone or path task with the guidance fixture.

    Parameters
    ----------
    task : {"rcm", "path"}
        RCM cone (section IV) or vision-guided path (section V).
    user : {"perfect", "human"}
        Autonomous mode (force along the preferred direction) or the human
        operator model (:mod:`models.users`).
    c, c_tau, k_d, force, human_gain : float or array_like, optional
        Admittance (m/(N s); rad/(N m s) for the cone), non-preferred
        compliance in ``[0, 1]``, closed-loop gain in ``[0, 1)``, nominal
        push (N; N m), operator corrective gain (N/m; N m/rad).  Arrays
        broadcast to the batch.  Defaults: :func:`models.params.paper_design`.
    servo_period, servo_delay, sensor_period, sensor_latency, human_delay : float, optional
        Timing (s): servo period ``T``; servo delay, sensor period and human
        delay whole multiples of ``T``; sensor latency a whole multiple of
        the sensor period.  Defaults: ``paper_design``.
    error_scale : float, optional
        Measured-error unit per metre (path, default pixels) or radian.
    path : {"sine", "line"} or SinePath or LinePath, optional
        Path geometry (default ``"sine"``, ``"line"`` with ``canonical``).
    cone : RcmCone, optional
        Reference cone (default half-angle 30 deg).
    initial_error : float or array_like
        Initial signed error (m for the path, along the start's left normal;
        rad for the cone, outwards).
    duration : float, optional
        Run time (s).  Path default: until the end point, at most
        ``max_duration``.  RCM: give ``duration`` or ``revolutions``.
    revolutions : float, optional
        RCM only: stop each member after this many revolutions about the
        cone axis (default 3).
    seed : int or array_like of int
        Seed(s) of ``numpy.random.default_rng``.
    human : HumanModel, optional
        Operator extras (default :class:`HumanModel`, or its ``canonical()``
        with ``canonical=True``).
    velocity_lag : float
        Velocity-loop time constant (s), default 0.
    force_filter_hz, virtual_mass, velocity_bandwidth_hz : optional
        The controller's own dynamics (:class:`models.controller.Controller`:
        force low-pass cut-off in Hz, None = off; rendered mass in kg, kg m^2
        on the cone, 0 = off; velocity-loop bandwidth in Hz, None = ideal,
        i.e. ``velocity_lag = 1/(2 pi f_v)``, not both).  The filter and the
        mass run in the generic tick loops.
    operator : models.operators.ArmSchedule or models.operators.Impedance, optional
        The operator's arm as a per-tick schedule (time-varying mass,
        damping, stiffness; ``timing="tick"`` is the arm of
        :class:`HumanModel`, ``"servo"`` acts on the current tick's motion)
        or a linear impedance at the servo rate (positive-real classes),
        along the error direction; one operator or one per batch member.
        Path task and ``user="human"`` only, not with an arm in ``human``;
        with no servo delay the hand velocity of each tick is solved for
        (:mod:`models.operators`).
    joint_hold : {"joint", "twist"}, optional
        RCM tick integration (default ``"joint"``; ``"twist"`` with
        ``canonical``).
    sensor_noise, sensor_resolution : float
        Rms noise and quantisation step of the measured coordinates (m for
        the camera, rad for the encoders), default 0.
    canonical : bool
        Defaults of the canonical linear model (straight path, operator
        extras off, exact rotation hold).  Explicit arguments still win.
    divergence_bound : float, optional
        Error beyond which a member counts as diverged (m or rad).
    record_stride : int, optional
        Record every this many ticks (default: the sensor frame, i.e. every
        camera frame for the path and every tick for the cone).
    max_duration : float, optional
        Path: upper limit of a run to the end point (default twice the
        nominal time plus 5 s).
    progress : bool, optional
        tqdm progress bar on stderr: ``None`` shows it only once a run has
        taken more than 2 s, ``True`` always, ``False`` never.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError
        Unknown task or user, out-of-range gains, non-positive periods or
        durations, delays that are not whole ticks, conflicting options; the
        message names the argument.
    TypeError
        Unknown keyword arguments.

    Examples
    --------
    Closed-loop autonomous RCM task for one revolution, starting 0.05 rad off
    the cone:

    >>> r = simulate("rcm", "perfect", k_d=0.5, initial_error=0.05,
    ...              revolutions=1, progress=False)
    >>> print(f"{float(r.errors[0]):.3f} rad -> {float(r.metrics['final_error']):.1e} rad")
    0.050 rad -> 9.3e-04 rad
    >>> bool(r.diverged), r.error_unit
    (False, 'rad')
    """
    if task not in TASKS:
        raise ValueError(f"task={task!r} is not one of {TASKS}")
    if user not in USERS:
        raise ValueError(f"user={user!r} is not one of {USERS}")
    if not isinstance(canonical, (bool, np.bool_)):
        raise ValueError(f"canonical={canonical!r} must be True or False")
    base = paper_design(task, user)
    given = dict(c=c, c_tau=c_tau, k_d=k_d, force=force,
                 servo_period=servo_period, servo_delay=servo_delay,
                 sensor_period=sensor_period, sensor_latency=sensor_latency,
                 human_gain=human_gain, human_delay=human_delay,
                 error_scale=error_scale)
    p = {k: (base[k] if v is None else v) for k, v in given.items()}

    # ---- batched gains ---------------------------------------------------
    arr = {
        "c": _check_range(p["c"], "c", 0.0, None, lo_open=True, hi_open=True),
        "c_tau": _check_range(p["c_tau"], "c_tau", 0.0, 1.0, lo_open=False,
                              hi_open=False),
        "k_d": _check_range(p["k_d"], "k_d", 0.0, 1.0, lo_open=False,
                            hi_open=True),
        "force": _check_range(p["force"], "force", 0.0, None, lo_open=True,
                              hi_open=True, unit="(N or N m)"),
        "human_gain": _check_range(p["human_gain"], "human_gain", 0.0, None,
                                   lo_open=False, hi_open=True),
    }
    seeds = _check_seed(seed)
    e0 = _check_range(initial_error, "initial_error", None, None,
                      lo_open=True, hi_open=True)
    # ---- timing ---------------------------------------------------------
    T = _scalar_time(p["servo_period"], "servo_period", positive=True)
    sdel = _scalar_time(p["servo_delay"], "servo_delay", positive=False)
    sper = _scalar_time(p["sensor_period"], "sensor_period", positive=True)
    slat = _scalar_time(p["sensor_latency"], "sensor_latency", positive=False)
    hdel = _scalar_time(p["human_delay"], "human_delay", positive=False)
    if isinstance(p["error_scale"], (bool, np.bool_)) or np.ndim(p["error_scale"]):
        raise ValueError(f"error_scale={p['error_scale']!r} must be a real scalar")
    scale = float(_check_range(p["error_scale"], "error_scale", 0.0, None,
                               lo_open=True, hi_open=True))
    vlag = _scalar_time(velocity_lag, "velocity_lag", positive=False)
    ctl = Controller(force_filter_hz, virtual_mass, velocity_bandwidth_hz,
                     task=task)
    if ctl.velocity_bandwidth_hz is not None:
        if vlag != 0:
            raise ValueError(
                f"velocity_lag={vlag:g} s and velocity_bandwidth_hz="
                f"{ctl.velocity_bandwidth_hz:g} Hz are the same element "
                f"(allowed: one of them; bandwidth f_v is velocity_lag = "
                f"1/(2 pi f_v))")
        vlag = ctl.velocity_lag
    if joint_hold is None:
        joint_hold = "twist" if canonical else "joint"
    robot = Robot(T, sdel, vlag, joint_hold)
    whole_multiple(sper, T, name="sensor_period", unit_name="servo_period",
                   minimum=1)
    sensor = Sensor(sper, slat, scale,
                    _scalar_time(sensor_noise, "sensor_noise", positive=False,
                                 unit=_UNIT[task]),
                    _scalar_time(sensor_resolution, "sensor_resolution",
                                 positive=False, unit=_UNIT[task]))
    N = sensor.frame_ticks(T)
    L = sensor.latency_frames
    dh = whole_multiple(hdel, T, name="human_delay", unit_name="servo_period",
                        maximum=MAX_DELAY_TICKS,
                        why=", models._checks.MAX_DELAY_TICKS: 0.5 s of delay at a "
                            "1 kHz servo; longer delays are outside the model's "
                            "physical range")
    if user == "perfect":
        if np.any(arr["human_gain"] != 0):
            raise ValueError(
                f"human_gain={float(np.max(arr['human_gain'])):g} is not allowed "
                f"with user='perfect' (allowed: 0; use user='human')")
        if dh != 0:
            raise ValueError(f"human_delay={hdel:g} s is not allowed with "
                             f"user='perfect' (allowed: 0; use user='human')")
        if human is not None:
            raise ValueError("human= is only used with user='human'")
    if human is None:
        human = HumanModel.canonical() if canonical else HumanModel()
    elif not isinstance(human, HumanModel):
        raise ValueError(f"human={human!r} must be a models.users.HumanModel")
    if operator is not None:
        from ..operators import ArmSchedule, Impedance

        if not isinstance(operator, (ArmSchedule, Impedance)):
            raise ValueError(f"operator={operator!r} must be a models.operators."
                             f"ArmSchedule or Impedance")
        if task != "path" or user != "human":
            raise ValueError(f"operator= is only used with task='path' and "
                             f"user='human' (got task={task!r}, user={user!r})")
        if human.has_arm:
            raise ValueError("give the arm in human= or operator=, not both "
                             f"(human has arm_mass={human.arm_mass:g}, arm_damping="
                             f"{human.arm_damping:g}, arm_stiffness={human.arm_stiffness:g})")

    # ---- geometry ---------------------------------------------------------
    if task == "path":
        if cone is not None:
            raise ValueError("cone= is only used with task='rcm'")
        if revolutions is not None:
            raise ValueError("revolutions= is only used with task='rcm' "
                             "(use duration= for the path)")
        if path is None:
            path = "line" if canonical else "sine"
        if isinstance(path, str):
            if path == "sine":
                geom = SinePath()
            elif path == "line":
                geom = LinePath()
            else:
                raise ValueError(f"path={path!r} is not one of ('sine', 'line') "
                                 f"or a SinePath/LinePath")
        elif isinstance(path, (SinePath, LinePath)):
            geom = path
        else:
            raise ValueError(f"path={path!r} is not one of ('sine', 'line') "
                             f"or a SinePath/LinePath")
    else:
        if path is not None:
            raise ValueError("path= is only used with task='path'")
        if cone is None:
            cone = RcmCone()
        elif not isinstance(cone, RcmCone):
            raise ValueError(f"cone={cone!r} must be a models.tasks.RcmCone")
        geom = cone

    # ---- batch ------------------------------------------------------------
    op_shape = (operator.members,) if operator is not None and operator.members > 1 else ()
    try:
        bshape = np.broadcast_shapes(*(a.shape for a in arr.values()),
                                     seeds.shape, e0.shape, op_shape)
    except ValueError as exc:
        raise ValueError(
            "batched arguments do not broadcast: " + ", ".join(
                f"{k} {np.shape(v)}" for k, v in
                list(arr.items()) + [("seed", seeds), ("initial_error", e0),
                                     ("operator members", op_shape)])
        ) from exc
    B = int(np.prod(bshape)) if bshape else 1
    flat = {k: np.broadcast_to(v, bshape).reshape(B).astype(float)
            for k, v in arr.items()}
    flat["seed"] = np.broadcast_to(seeds, bshape).reshape(B)
    flat["initial_error"] = np.broadcast_to(e0, bshape).reshape(B).astype(float)

    # ---- bounds and duration ----------------------------------------------
    if divergence_bound is None:
        divergence_bound = DIVERGENCE_BOUND[task]
    bound = _scalar_time(divergence_bound, "divergence_bound", positive=True,
                         unit=_UNIT[task])
    if np.any(np.abs(flat["initial_error"]) >= bound):
        raise ValueError(
            f"initial_error={float(np.max(np.abs(flat['initial_error']))):g} "
            f"is outside (-{bound:g}, {bound:g}) (the divergence bound)")
    if duration is not None and revolutions is not None:
        raise ValueError("give duration= or revolutions=, not both")
    speed = flat["c"] * flat["force"]  # m/s or rad/s along the reference
    step = float(np.max(speed)) * T
    if not step <= MAX_STEP:
        i = int(np.argmax(speed))
        raise ValueError(
            f"force={flat['force'][i]:g} {'N' if task == 'path' else 'N m'} with "
            f"c={flat['c'][i]:g} moves the tool c F T = {step:.3g} "
            f"{_UNIT[task]} a servo tick (allowed: at most {MAX_STEP:g} "
            f"{_UNIT[task]}, models.simulate.MAX_STEP)")
    # the operator's correction at the divergence bound moves the tool at
    # most MAX_STEP a tick, and the measured error at the bound stays far
    # below overflow in the law's norms (its squares: MAX_MAGNITUDE^2 < 1e308)
    hstep = float(np.max(flat["c"] * flat["c_tau"] * flat["human_gain"])) * T * bound
    if not hstep <= MAX_STEP:
        i = int(np.argmax(flat["c"] * flat["c_tau"] * flat["human_gain"]))
        raise ValueError(
            f"human_gain={flat['human_gain'][i]:g} "
            f"{'N/m' if task == 'path' else 'N m/rad'} with c={flat['c'][i]:g} and "
            f"c_tau={flat['c_tau'][i]:g} moves the tool c c_tau K_h T e = {hstep:.3g} "
            f"{_UNIT[task]} a servo tick at the divergence bound e = {bound:g} "
            f"(allowed: at most {MAX_STEP:g} {_UNIT[task]}, models.simulate.MAX_STEP)")
    if not scale * bound <= MAX_MAGNITUDE:
        raise ValueError(
            f"error_scale={scale:g} makes the measured error at the divergence "
            f"bound {bound:g} {_UNIT[task]} {scale * bound:.3g} error units (allowed: "
            f"at most {MAX_MAGNITUDE:g}, models.simulate.MAX_MAGNITUDE: the law "
            f"squares it)")
    max_given = max_duration
    if task == "path":
        nominal = float(np.max(np.abs(geom.arc_length(geom.start, geom.end))
                               / speed))
        if duration is None:
            if max_duration is None:
                max_duration = 2.0 * nominal + 5.0
            run_time = _scalar_time(max_duration, "max_duration", positive=True)
        else:
            run_time = _scalar_time(duration, "duration", positive=True)
        n_rev = None
    else:
        if max_duration is not None:
            raise ValueError("max_duration= is only used with task='path'")
        if duration is not None:
            run_time = _scalar_time(duration, "duration", positive=True)
            n_rev = None
        else:
            n_rev = _REVOLUTIONS_DEFAULT if revolutions is None else \
                _scalar_time(revolutions, "revolutions", positive=True, unit="")
            run_time = 1.5 * n_rev * 2.0 * math.pi / float(np.min(speed)) + 1.0
    ticks = run_time / T
    if not (math.isfinite(ticks) and ticks <= MAX_TICKS):
        raise ValueError(_too_long(task, run_time, T, ticks, duration, revolutions,
                                   max_given, n_rev, speed, arr, base))
    n_ticks = max(1, int(math.ceil(ticks - 1e-9)))
    if record_stride is None:
        record_stride = N
    record_stride = check_int(record_stride, "record_stride", 1, MAX_TICKS)

    # ---- random streams ----------------------------------------------------
    uniq, member_rng = np.unique(flat["seed"], return_inverse=True)
    # Generator(PCG64(seed)) is numpy.random.default_rng(seed), built directly
    # (only the operator model and a noisy sensor draw from them; building
    # one costs ~7 us)
    if user == "human" or sensor.noise > 0:
        rngs = [np.random.Generator(np.random.PCG64(int(s))) for s in uniq]
    else:
        rngs = []
    timing = dict(T=T, d=robot.delay_ticks, N=N, L=L, dh=dh)
    op_rt = None if operator is None else operator._runtime(B, T, flat["initial_error"])
    bar = _progress(progress, n_ticks)
    try:
        if task == "path" and not (ctl.filters or ctl.has_mass) and op_rt is None and \
                _frame_loop_applies(user, human, robot, record_stride, N):
            raw = _run_path_frames(geom, sensor, user, human, flat, timing,
                                   n_ticks, record_stride, bound, rngs,
                                   member_rng, bar)
        elif task == "path" and _FAST_LINE and line_loop_applies(
                geom, user, human, robot, sensor, record_stride, timing, ctl, op_rt):
            raw = _run_line_true(geom, robot, sensor, user, human, flat, timing,
                                 n_ticks, record_stride, bound, rngs, member_rng, bar)
        elif task == "path":
            raw = _run_path(geom, robot, sensor, user, human, flat, timing,
                            n_ticks, record_stride, bound, rngs, member_rng,
                            bar, ctl, op_rt)
        elif _FAST_CONE and cone_loop_applies(user, human, robot, sensor, N, ctl,
                                                 record_stride):
            raw = _run_rcm_canonical(geom, robot, sensor, user, human, flat, timing,
                                     n_ticks, record_stride, bound, n_rev, bar)
        else:
            raw = _run_rcm(geom, robot, sensor, user, human, flat, timing,
                           n_ticks, record_stride, bound, rngs, member_rng,
                           bar, n_rev, ctl)
    finally:
        if bar is not None:
            bar.close()
    metrics = _metrics(task, geom, raw, flat["initial_error"], n_rev)

    def shaped(x, tail=()):
        return x.reshape((x.shape[0],) + bshape + tail)

    params = {k: np.broadcast_to(v, bshape).copy() if np.ndim(v) else float(v)
              for k, v in arr.items()}
    params.update(servo_period=T, servo_delay=sdel, sensor_period=sper,
                  sensor_latency=slat, human_delay=hdel, error_scale=scale,
                  seed=np.broadcast_to(seeds, bshape).copy(),
                  initial_error=np.broadcast_to(e0, bshape).copy())
    options = dict(geometry=geom, human=human if user == "human" else None,
                   operator=operator,
                   robot=robot, sensor=sensor, controller=ctl,
                   divergence_bound=bound,
                   record_stride=record_stride, canonical=bool(canonical),
                   revolutions=n_rev, n_ticks=raw["n_ticks"])
    return SimulationResult(
        task=task, user=user, time=raw["time"],
        states=shaped(raw["states"], raw["states"].shape[2:]),
        tool=shaped(raw["tool"], (3,)),
        forces=shaped(raw["forces"], raw["forces"].shape[2:]),
        errors=shaped(raw["errors"]),
        metrics={k: v.reshape(bshape) for k, v in metrics.items()},
        diverged=raw["diverged"].reshape(bshape),
        divergence_time=raw["divergence_time"].reshape(bshape),
        error_unit="m" if task == "path" else "rad",
        params=params, options=options,
        along=shaped(raw["s"] if task == "path" else raw["azimuth"]))


def _too_long(task, run_time, T, ticks, duration, revolutions, max_duration,
              n_rev, speed, arr, base):
    """The message of a run longer than :data:`MAX_TICKS`, naming what set it."""
    limit = (f"(allowed: at most {MAX_TICKS} ticks, models.simulate.MAX_TICKS: "
             f"{MAX_TICKS * T:.3g} s at servo_period={T:g} s)")
    n = f"{ticks:.3g}" if math.isfinite(ticks) else "infinitely many"
    if duration is not None:
        return f"duration={float(duration):g} s is {n} ticks {limit}"
    if max_duration is not None:
        return f"max_duration={float(max_duration):g} s is {n} ticks {limit}"
    if revolutions is not None:
        return (f"revolutions={float(revolutions):g} take {run_time:.3g} s at c F = "
                f"{float(np.min(speed)):.3g} rad/s: {n} ticks {limit}")
    # the default run time: the path to its end (twice plus 5 s) or the
    # default revolutions; too long because of a tiny speed or servo period
    what = "the path to its end point (twice, plus 5 s)" if task == "path" \
        else f"{n_rev:g} revolutions"
    slow = float(np.min(speed))
    if math.isfinite(run_time) and run_time / base["servo_period"] <= MAX_TICKS:
        return f"servo_period={T:g} s: {what} takes {run_time:.3g} s, {n} ticks {limit}"
    # at the paper's servo period too: the speed c F is too low

    def below(k):
        return math.log(float(np.min(arr[k])) / float(base[k]))

    key = min(("force", "c"), key=below)
    unit = "m/s" if task == "path" else "rad/s"
    return (f"{key}={float(np.min(arr[key])):g}: at c F = {slow:.3g} {unit} {what} "
            f"takes {run_time:.3g} s, {n} ticks {limit}; give duration= or a "
            f"larger {key}")


def _progress(progress, total):
    if progress is False:
        return None
    if progress is not None and progress is not True:
        raise ValueError(f"progress={progress!r} must be True, False or None")
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="tick", delay=0 if progress else 2.0,
                leave=False, desc="simulate")


