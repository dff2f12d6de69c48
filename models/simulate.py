r"""Discrete-time simulator of the paper's two tasks (sections IV and V).

:func:`simulate` runs the RCM cone or the sine (or straight) path with the
guidance virtual fixture of eqs. (8) and (11) (:mod:`models.fixture`), a
kinematic velocity-controlled robot (:mod:`models.robot`), a sampled error
sensor (:mod:`models.sensors`) and a perfect or human user
(:mod:`models.users`), for a duration, to the path's end point, or for a
number of cone revolutions.  Keyword names are the canonical keywords of the
project (``c, c_tau, k_d, force, servo_period, servo_delay, sensor_period,
sensor_latency, human_gain, human_delay, error_scale``), with defaults from
:func:`models.params.paper_design`.

Tick ``k`` (period ``T``), in this order:

1. every ``N`` ticks the sensor samples the tool (camera: tool position,
   closest point, tangent and signed error; encoders: joint angles); the
   fixture uses the frame ``L`` frames old: the preferred direction ``D``
   (path tangent, eq. 17; base z, eq. 12) and the error ``u`` (signed vector
   to the closest point times ``error_scale``; ``u = [0; z x n]``, eq. 16);
   before the first available frame ``u = 0`` and ``D`` is the start's;
2. the user force: perfect user ``F D``; human operator: push along the
   direction seen, corrective ``-K_h e`` from the error seen ``d_h`` ticks
   earlier, optional arm impedance, tremor and sensor noise;
3. the fixture velocity ``v = c([D_g] + c_tau <D_g>) f`` (eqs. 8, 11);
4. the command is applied ``d`` ticks later (servo delay), optionally through
   a first-order velocity loop, and integrated over the tick: the path tool
   moves by ``T v``; the RCM joints by ``T J(q)^-1 omega`` (joint-rate hold,
   forward Euler in joint space) or by the exact rotation ``exp(T omega)``.

With ``path="line"``, the perfect user or :meth:`HumanModel.canonical`, no
sensor noise and (RCM) ``joint_hold="twist"`` - all selected at once by
``canonical=True`` - the simulator is the canonical linear model of the
brief at small error: ``e[k+1] = e[k] + T v_n[k - d]`` with
``v_n = -c (1 - c_tau) F g e_m - c c_tau K_h e[k - d_h]``,
``g = k_d / (1 - k_d)``.

Batch mode
----------
``c, c_tau, k_d, force, human_gain, seed`` and ``initial_error`` may be
arrays; they broadcast to the batch shape and all members run together,
vectorised with numpy (one Python loop over the ticks, none over the batch).
Each member's random signals come from ``numpy.random.default_rng(seed)`` of
its own seed, so a member's run does not depend on the rest of the batch
(members sharing a seed share their noise: common random numbers).

Divergence
----------
A member whose error exceeds ``divergence_bound`` (default 5 mm for the path,
0.25 rad for the cone), becomes non-finite, or (RCM) nears the Euler
singularity ``|cos theta2| < 1e-3`` is stopped there: it is flagged
``diverged`` with its ``divergence_time``, its state is frozen, and its
metrics are computed up to that time (never NaN).

Performance
-----------
The path task's common configurations (the perfect user, or an operator who
sees the display without arm impedance; no velocity lag; records at camera
frames) run through a frame loop (``_run_path_frames``): one camera frame per
pass on preallocated buffers, the law of eqs. (8), (11) as one block of
numpy calls over the frame's ticks (two frames when the sensor latency is at
least one frame), a closest-point search that repeats
:meth:`SinePath._solve`'s operations with fewer calls.  It performs the
generic tick loop's floating-point operations in the same order, so its
results are bitwise those of the generic loop (tested over delays,
latencies, frame lengths, noise, divergence and end-point stops).
:func:`benchmark_simulation` measures it against the per-step scalar Python
loop of the same model, in this process and split over worker processes.
"""

from __future__ import annotations

import math
import numbers
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ._checks import check_range, check_time
from .fixture import _EPS, _frame_terms, _velocity_single
from .params import PIXEL_AREA, TASKS, USERS, paper_design
from .robot import Robot, whole_multiple
from .sensors import Sensor
from .tasks import (
    LinePath,
    RcmCone,
    SinePath,
    euler_xyz_from_matrix,
    euler_xyz_matrix,
    euler_xyz_rates,
    tool_axis,
)
from .users import HumanModel, _HumanSignals

__all__ = [
    "simulate",
    "SimulationResult",
    "benchmark_simulation",
    "paper_path_trials",
    "paper_rcm_runs",
    "plot_rcm_views",
    "plot_path",
    "CANONICAL_KEYWORDS",
    "DIVERGENCE_BOUND",
]

#: The canonical keywords shared by every model and command line.
CANONICAL_KEYWORDS = ("c", "c_tau", "k_d", "force", "servo_period",
                      "servo_delay", "sensor_period", "sensor_latency",
                      "human_gain", "human_delay", "error_scale")

#: Default divergence bounds: path (m), cone (rad).
DIVERGENCE_BOUND = {"path": 5e-3, "rcm": 0.25}

_BATCH = ("c", "c_tau", "k_d", "force", "human_gain")
_REVOLUTIONS_DEFAULT = 3.0
_TOL_FACTOR = 1e-13  # closest-point tolerance, in wavelengths


# --------------------------------------------------------------------------
# result
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class SimulationResult:
    """Trajectories and metrics of a (batch of) simulation(s).

    Array axes: ``n`` recorded ticks first, then the batch shape ``...``
    (empty for a single run).

    Attributes
    ----------
    task, user : str
    time : ndarray, shape (n,)
        Recording times (s).
    states : ndarray, shape (n, ..., q)
        Path: tool position ``(x, y)`` (m).  RCM: joints
        ``q = [x y z theta1 theta2 theta3]`` (eq. 14; m and rad).
    tool : ndarray, shape (n, ..., 3)
        Tool tip (m; the RCM tip at unit tool length from the RCM point).
    forces : ndarray, shape (n, ..., m)
        User force on the handle (N; RCM: torque, N m, base frame).
    errors : ndarray, shape (n, ..., )
        True signed error (path: normal offset, m, + to the left of the
        direction of travel; RCM: cone-angle deviation, rad, + outwards).
    metrics : dict of ndarray, each of the batch shape
        ``mean_error``, ``rms_error``, ``max_error``, ``final_error``
        (absolute values, in ``error_unit``, over the run up to the end point,
        the last revolution or divergence), ``execution_time`` (s: start to
        end point for the path, to the last revolution for the cone, or the
        run time), ``growth`` (the largest ``|e|`` over the last quarter of
        that run divided by ``|initial_error|``, or by the largest ``|e|``
        over the first quarter when the initial error is 0; > 1 grows, < 1
        decays), ``completed`` (end point reached / revolutions done).  Path
        only: ``area`` (m^2, the area between the tool trajectory and the
        path from the start to the end point reached, ``int |e| ds``),
        ``area_px`` (that area in pixels of 0.002 mm^2, the paper's error
        unit of Tables I-II as we read it), ``mean_distance`` (``area`` over
        the arc length covered, m).  RCM only: ``revolutions``.
    diverged : ndarray of bool, batch shape
    divergence_time : ndarray, batch shape
        Time of divergence (s), ``inf`` where the member did not diverge.
    error_unit : str
        ``"m"`` (path) or ``"rad"`` (RCM).
    along : ndarray, shape (n, ...), optional
        Position along the reference at each record: path, the ``x`` of the
        closest point of the true error (m); RCM, the tool's azimuth about
        the cone axis (rad, unwrapped).
    params : dict
        The canonical keywords used (batched ones broadcast to the batch
        shape), ``seed`` and ``initial_error``.
    options : dict
        The model options (geometry, human model, robot, sensor, bounds).
    """

    task: str
    user: str
    time: np.ndarray
    states: np.ndarray
    tool: np.ndarray
    forces: np.ndarray
    errors: np.ndarray
    metrics: dict
    diverged: np.ndarray
    divergence_time: np.ndarray
    error_unit: str
    params: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    along: np.ndarray = None

    @property
    def batch_shape(self):
        """The batch shape ``...`` (``()`` for a single run)."""
        return self.diverged.shape

    def member(self, index):
        """The result of one member (``index`` into the batch shape)."""
        index = np.index_exp[index] if not isinstance(index, tuple) else index
        if len(index) != len(self.batch_shape):
            raise ValueError(
                f"index={index!r} must have {len(self.batch_shape)} entries "
                f"(batch shape {self.batch_shape})")
        sl = (slice(None),) + index

        def pick(v):
            return v[index] if np.ndim(v) >= len(self.batch_shape) else v

        return SimulationResult(
            self.task, self.user, self.time, self.states[sl], self.tool[sl],
            self.forces[sl], self.errors[sl],
            {k: np.asarray(v)[index] for k, v in self.metrics.items()},
            self.diverged[index], self.divergence_time[index],
            self.error_unit,
            {k: (np.broadcast_to(v, self.batch_shape)[index]
                 if np.ndim(v) else v) for k, v in self.params.items()},
            self.options, None if self.along is None else self.along[sl])

    def summary(self, index=None):
        """A JSON-friendly dict of the metrics of one member (floats)."""
        r = self if index is None else self.member(index)
        if r.batch_shape:
            raise ValueError("summary() needs a single member: pass index=")
        out = {k: (bool(v) if np.asarray(v).dtype == bool else float(v))
               for k, v in r.metrics.items()}
        out["diverged"] = bool(r.diverged)
        dt = float(r.divergence_time)
        out["divergence_time_s"] = dt if math.isfinite(dt) else None
        out["error_unit"] = r.error_unit
        out["duration_s"] = float(r.time[-1]) if r.time.size else 0.0
        return out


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


def _scalar_time(value, name, *, positive):
    return check_time(value, name, positive=positive)


def simulate(task, user, *, c=None, c_tau=None, k_d=None, force=None,
             servo_period=None, servo_delay=None, sensor_period=None,
             sensor_latency=None, human_gain=None, human_delay=None,
             error_scale=None, path=None, cone=None, initial_error=0.0,
             duration=None, revolutions=None, seed=0, human=None,
             velocity_lag=0.0, joint_hold=None, sensor_noise=0.0,
             sensor_resolution=0.0, canonical=False, divergence_bound=None,
             record_stride=None, max_duration=None, progress=None):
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
    if joint_hold is None:
        joint_hold = "twist" if canonical else "joint"
    robot = Robot(T, sdel, vlag, joint_hold)
    whole_multiple(sper, T, name="sensor_period", unit_name="servo_period",
                   minimum=1)
    sensor = Sensor(sper, slat, scale,
                    _scalar_time(sensor_noise, "sensor_noise", positive=False),
                    _scalar_time(sensor_resolution, "sensor_resolution",
                                 positive=False))
    N = sensor.frame_ticks(T)
    L = sensor.latency_frames
    dh = whole_multiple(hdel, T, name="human_delay", unit_name="servo_period")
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
    try:
        bshape = np.broadcast_shapes(*(a.shape for a in arr.values()),
                                     seeds.shape, e0.shape)
    except ValueError as exc:
        raise ValueError(
            "batched arguments do not broadcast: " + ", ".join(
                f"{k} {np.shape(v)}" for k, v in
                list(arr.items()) + [("seed", seeds), ("initial_error", e0)])
        ) from exc
    B = int(np.prod(bshape)) if bshape else 1
    flat = {k: np.broadcast_to(v, bshape).reshape(B).astype(float)
            for k, v in arr.items()}
    flat["seed"] = np.broadcast_to(seeds, bshape).reshape(B)
    flat["initial_error"] = np.broadcast_to(e0, bshape).reshape(B).astype(float)

    # ---- bounds and duration ----------------------------------------------
    if divergence_bound is None:
        divergence_bound = DIVERGENCE_BOUND[task]
    bound = _scalar_time(divergence_bound, "divergence_bound", positive=True)
    if np.any(np.abs(flat["initial_error"]) >= bound):
        raise ValueError(
            f"initial_error={float(np.max(np.abs(flat['initial_error']))):g} "
            f"is outside (-{bound:g}, {bound:g}) (the divergence bound)")
    if duration is not None and revolutions is not None:
        raise ValueError("give duration= or revolutions=, not both")
    speed = flat["c"] * flat["force"]  # m/s or rad/s along the reference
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
                _scalar_time(revolutions, "revolutions", positive=True)
            run_time = 1.5 * n_rev * 2.0 * math.pi / float(np.min(speed)) + 1.0
    n_ticks = max(1, int(math.ceil(run_time / T - 1e-9)))
    if record_stride is None:
        record_stride = N
    if isinstance(record_stride, (bool, np.bool_)) or \
            not isinstance(record_stride, (numbers.Integral,)) or record_stride < 1:
        raise ValueError(f"record_stride={record_stride!r} must be an integer >= 1")
    record_stride = int(record_stride)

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
    bar = _progress(progress, n_ticks)
    try:
        if task == "path":
            raw = _run_path(geom, robot, sensor, user, human, flat, timing,
                            n_ticks, record_stride, bound, rngs, member_rng,
                            bar)
        else:
            raw = _run_rcm(geom, robot, sensor, user, human, flat, timing,
                           n_ticks, record_stride, bound, rngs, member_rng,
                           bar, n_rev)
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
                   robot=robot, sensor=sensor, divergence_bound=bound,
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


def _progress(progress, total):
    if progress is False:
        return None
    if progress is not None and progress is not True:
        raise ValueError(f"progress={progress!r} must be True, False or None")
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="tick", delay=0 if progress else 2.0,
                leave=False, desc="simulate")


class _Recorder:
    """Preallocated recording buffers (component-first per record)."""

    def __init__(self, n_ticks, stride, B, n_state, m, pad=0):
        n = n_ticks // stride + 2  # every stride-th tick and the last
        self.i = 0
        self.time = np.empty(n)
        # ``pad`` zero rows after the state's (the path's tool z = 0): the
        # states are a view of the padded buffer (np.zeros: the zero rows
        # are never written)
        self.buf = np.zeros((n, n_state + pad, B)) if pad else \
            np.empty((n, n_state, B))
        self.states = self.buf[:, :n_state]
        self.forces = np.empty((n, m, B))
        self.errors = np.empty((n, B))
        self.extra = np.empty((n, B))

    def add(self, t, states, forces, errors, extra):
        i = self.i
        self.time[i] = t
        self.states[i] = states
        self.forces[i] = forces
        self.errors[i] = errors
        self.extra[i] = extra
        self.i = i + 1

    def padded(self):
        """The recorded states with their zero rows, (n records, B, n_state +
        pad)."""
        return np.moveaxis(self.buf[:self.i], 1, -1)

    def arrays(self):
        n = self.i
        return (self.time[:n], np.moveaxis(self.states[:n], 1, -1),
                np.moveaxis(self.forces[:n], 1, -1), self.errors[:n],
                self.extra[:n])


# --------------------------------------------------------------------------
# path task
# --------------------------------------------------------------------------
def _path_closest(geom, px, py, guess, tol):
    """Closest point on flat arrays: (s, cx, cy, tx, ty, e)."""
    if isinstance(geom, LinePath):
        z = np.zeros_like(px)
        return px.copy(), px.copy(), z, z + 1.0, z.copy(), py.copy()
    return geom._solve(px, py, guess, tol)


def _camera_reading(sensor, pos, cam_noise, frame):
    """The camera's tool position ``(x, y)`` of one frame: the true position
    plus the frame's row of ``cam_noise`` (when the sensor has noise), then
    quantised (when it has a resolution)."""
    mx, my = pos[0], pos[1]
    if sensor.noise > 0:
        nz = cam_noise[frame]
        mx, my = mx + nz[0], my + nz[1]
    if sensor.noise > 0 or sensor.resolution > 0:
        mx, my = sensor.quantise(mx), sensor.quantise(my)
    return mx, my


def _guess(cp, px, py):
    """Start for a closest-point search: the closest point ``cp`` of an
    earlier frame advanced along its tangent by the tool's tangential
    offset.  The camera's search of frame ``j`` starts from the closest
    point of frame ``j - 2`` (the path's start for ``j < 2``), so that the
    frame loop can solve two frames at once (:func:`_run_path_frames`):
    two frames back the guess is as good as one back (two safeguarded
    Halley steps on the paper's path either way)."""
    s, cx, cy, tx, ty = cp[:5]
    return s + ((px - cx) * tx + (py - cy) * ty) * tx


def _display_force(push, Dt, Kh, ring_e, k, dh, N, L, R, zeroB):
    """The displayed operator's force at tick ``k`` before tremor and noise:
    push along the displayed tangent, ``-K_h e`` along its normal with ``e``
    the error displayed ``d_h`` ticks earlier (zero before the first)."""
    jh = (k - dh) // N - L
    eh = ring_e[jh % R] if (k >= dh and jh >= 0) else zeroB
    return push * Dt + np.stack([(Kh * eh) * Dt[1], -(Kh * eh) * Dt[0]])


def _run_path(geom, robot, sensor, user, human, P, timing, n_ticks, stride,
              bound, rngs, member_rng, bar):
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    B = P["c"].size
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    tol = _TOL_FACTOR * getattr(geom, "wavelength", 1.0)
    is_human = user == "human"
    sees_true = is_human and human.sees == "true"
    arm = is_human and human.has_arm
    need_true = sees_true or arm
    noisy = sensor.noise > 0 or sensor.resolution > 0
    if _FAST_PATH and not need_true and robot.lag_alpha == 1.0 \
            and stride % N == 0:
        return _run_path_frames(geom, sensor, user, human, P, timing, n_ticks,
                                stride, bound, rngs, member_rng, bar)
    # start on the path, initial error along the left normal
    sx0, sy0 = (float(v) for v in geom.point(geom.start))
    tx0, ty0 = (float(v) for v in geom.tangent(geom.start))
    e0 = P["initial_error"]
    pos = np.empty((2, B))
    pos[0] = sx0 - ty0 * e0
    pos[1] = sy0 + tx0 * e0
    start_cp = tuple(np.full(B, v) for v in (geom.start, sx0, sy0, tx0, ty0)) \
        + (np.zeros(B),)
    # frame ring: tangent (2, B) and measured signed error (m)
    R = L + dh // N + 3
    ring_t = np.empty((R, 2, B))
    ring_e = np.empty((R, B))
    pre_t = np.empty((2, B))
    pre_t[0], pre_t[1] = tx0, ty0
    zeroB = np.zeros(B)
    cam_cp = start_cp
    cam_back = (start_cp, start_cp)  # the closest points of frames j - 2, j - 1
    # human signals
    sig = _HumanSignals(human, F, 2, T, rngs, member_rng) if is_human else None
    if is_human:
        sig.start_push(N * T)  # the push magnitude changes at the frame rate
    if is_human:
        trem = human.tremor > 0
        S, C = sig.trem_x0.copy(), sig.trem_x1.copy()  # tremor x[k], x[k+1]
        ta, tb = sig.tremor_tables(N)
        true_ring_e = np.zeros((dh + 1, B))
        e_hist = None
    chunk = N * max(1, 2048 // N)
    noise = None
    cam_noise = None
    # servo delay line (the last d commands) and velocity lag
    vhist = np.zeros((2, d, B))
    alpha = robot.lag_alpha
    vlag = np.zeros((2, B)) if alpha < 1.0 else None
    active = np.ones(B, dtype=bool)
    all_active = True
    diverged = np.zeros(B, dtype=bool)
    div_time = np.full(B, np.inf)
    done = np.zeros(B, dtype=bool)
    end_time = np.full(B, np.nan)
    prev_s = np.full(B, geom.start)
    end = geom.end
    rec = _Recorder(n_ticks, stride, B, 2, 2, pad=1)
    f = np.zeros((2, B))
    v_frame = None
    f_base = np.zeros((2, B))
    true_cp = start_cp
    Dt = pre_t
    terms = None
    k_stop = n_ticks
    k = 0
    while True:
        if k % chunk == 0 and k < n_ticks:
            K = min(chunk, n_ticks - k)
            k0 = k
            if is_human:
                noise = sig.noise_chunk(K)
            if sensor.noise > 0:
                nf = K // N + 1  # frames in the chunk, and the last tick
                cam_noise = np.stack([g.standard_normal((nf, 2)) for g in rngs],
                                     axis=-1)[..., member_rng] * sensor.noise
        frame = k % N == 0
        if frame:
            j = k // N
            mx, my = _camera_reading(sensor, pos, cam_noise, (k - k0) // N)
            cam_cp = _path_closest(geom, mx, my, _guess(cam_back[0], mx, my), tol)
            cam_back = (cam_back[1], cam_cp)  # frames j - 1, j
            slot = j % R
            ring_t[slot, 0], ring_t[slot, 1] = cam_cp[3], cam_cp[4]
            ring_e[slot] = cam_cp[5]
            # divergence and end point (on the measurement)
            err_abs = np.abs(cam_cp[5])
            newly_div = active & ~(err_abs <= bound)
            if newly_div.any():
                diverged |= newly_div
                div_time[newly_div] = k * T
            s_now = cam_cp[0]
            newly_end = active & ~newly_div & (s_now >= end)
            if newly_end.any():
                ds = s_now - prev_s
                frac = np.divide(end - prev_s, ds, out=np.ones(B), where=ds > 0)
                frac = np.clip(frac, 0.0, 1.0)
                t_cross = (k - N) * T + frac * N * T if k > 0 else 0.0
                end_time[newly_end] = np.broadcast_to(t_cross, B)[newly_end]
                done |= newly_end
            prev_s = s_now
            if newly_div.any() or newly_end.any():
                active = ~(diverged | done)
                all_active = bool(active.all())
            # fixture inputs: the frame L frames old (eq. 17 and u)
            jf = j - L
            if jf >= 0:
                Dt = ring_t[jf % R]
                ef = ring_e[jf % R]
            else:
                Dt, ef = pre_t, zeroB
            # u = s (closest - tool) = -s e n, n = (-ty, tx)
            u = np.empty((2, B))
            u[0] = (s_err * ef) * Dt[1]
            u[1] = -(s_err * ef) * Dt[0]
            terms = _frame_terms(Dt, u, kd)
            # the same terms with a tick axis, for blocks of ticks (2, n, B)
            terms_blk = (terms[0][:, None], terms[1][:, None], terms[2],
                         terms[3])
            if is_human:
                push = sig.next_push()
            else:
                f = F * Dt  # perfect user: F along the preferred direction
                v_frame = _velocity_single(f, Dt, c, ct, kd, terms)
        # ---- true error when needed this tick ----------------------------
        recording = k % stride == 0
        if need_true or (recording and (noisy or not frame)):
            true_cp = _path_closest(geom, pos[0], pos[1],
                                    _guess(true_cp, pos[0], pos[1]), tol)
        elif frame:
            true_cp = cam_cp
        if k == n_ticks or not active.any():
            rec.add(k * T, pos, f, true_cp[5], true_cp[0])
            k_stop = k
            break
        # ---- a block of ticks k .. k + n - 1 (to the next frame) that share
        # D and u: their forces and fixture velocities are evaluated
        # together, with the same elementwise operations as tick by tick
        # (so the same numbers); positions accumulate tick by tick
        n = 1 if need_true else min(N - k % N, n_ticks - k)
        if is_human:
            if need_true:
                # push along the direction seen now; corrective force -K_h e
                # along the normal seen now, e the error seen d_h ticks before
                th = np.stack([true_cp[3], true_cp[4]])
                if sees_true:
                    slot = k % (dh + 1)
                    true_ring_e[slot] = true_cp[5]
                    eh = true_ring_e[(k - dh) % (dh + 1)] if k >= dh else zeroB
                    f_base = push * th + np.stack([(Kh * eh) * th[1],
                                                   -(Kh * eh) * th[0]])
                elif frame or (k - dh) % N == 0:
                    f_base = _display_force(push, Dt, Kh, ring_e, k, dh, N, L,
                                            R, zeroB)
                f = f_base
                if trem:
                    f = f + S
                    S, C = C, sig.trem_c2 * C - S
                if noise is not None:
                    f = f + noise[k - k0]
                if arm:
                    e_now = true_cp[5]
                    if e_hist is None:
                        e_hist = (e_now.copy(), e_now.copy())
                    e1, e2 = e_hist
                    fa = -(human.arm_mass * (e_now - 2.0 * e1 + e2) / (T * T)
                           + human.arm_damping * (e_now - e1) / T
                           + human.arm_stiffness * e_now)
                    e_hist = (e_now.copy(), e1)
                    f = f + fa * np.stack([-th[1], th[0]])
                fblk = f[:, None]
                vblk = _velocity_single(f, Dt, c, ct, kd, terms)[:, None]
            else:
                # the displayed operator: push along the displayed direction,
                # corrective force -K_h e along its normal, e the error
                # displayed d_h ticks earlier (it changes within the block
                # where (k - d_h) is a multiple of N)
                fblk = np.empty((2, n, B))
                if trem:  # the block's tremor from the state (x[k], x[k+1])
                    tblk = ta[:n] * C[:, None] - tb[:n] * S[:, None]
                    S, C = ta[n] * C - tb[n] * S, ta[n + 1] * C - tb[n + 1] * S
                i = 0
                while i < n:
                    kk = k + i
                    if i == 0 or (kk - dh) % N == 0:
                        f_base = _display_force(push, Dt, Kh, ring_e, kk, dh,
                                                N, L, R, zeroB)
                    i_end = min(n, i + ((dh - kk - 1) % N) + 1)
                    if trem:
                        np.add(f_base[:, None], tblk[:, i:i_end],
                               out=fblk[:, i:i_end])
                    else:
                        fblk[:, i:i_end] = f_base[:, None]
                    i = i_end
                if noise is not None:
                    fblk += noise[k - k0:k - k0 + n].transpose(1, 0, 2)
                vblk = _velocity_single(fblk, Dt[:, None], c, ct, kd, terms_blk)
        else:
            fblk = np.broadcast_to(f[:, None], (2, n, B))
            vblk = np.broadcast_to(v_frame[:, None], (2, n, B))
        # servo delay: the applied velocities are the commands d ticks old
        if d:
            cat = np.concatenate([vhist, vblk], axis=1)
            va = cat[:, :n]
            vhist = cat[:, n:]
        else:
            va = vblk
        if vlag is not None:  # first-order velocity loop, tick by tick
            va = va.copy()
            for i in range(n):
                vlag += alpha * (va[:, i] - vlag)
                va[:, i] = vlag
        if not all_active:
            va = va * active
        # positions at the ticks of the block, accumulated in order
        acc = np.empty((n + 1, 2, B))
        acc[0] = pos
        np.multiply(T, va.transpose(1, 0, 2), out=acc[1:])
        if recording:
            rec.add(k * T, pos, fblk[:, 0], true_cp[5], true_cp[0])
        inner = [i for i in range(1, n) if (k + i) % stride == 0]
        if inner:
            for i in range(n):
                np.add(acc[i], acc[i + 1], out=acc[i + 1])
            for i in inner:
                p = acc[i]
                true_cp = _path_closest(geom, p[0], p[1],
                                        _guess(true_cp, p[0], p[1]), tol)
                rec.add((k + i) * T, p, fblk[:, i], true_cp[5], true_cp[0])
            pos = acc[n].copy()
        else:  # reduce along axis 0 adds in order: the same sums
            pos = np.add.reduce(acc, axis=0)
        f = fblk[:, n - 1]
        if bar is not None:
            bar.update(n)
        k += n
    time_, states, forces, errors, s_rec = rec.arrays()
    tool = rec.padded()  # (x, y, 0); states is a view of it
    return dict(time=time_, states=states, tool=tool, forces=forces,
                errors=errors, s=s_rec, diverged=diverged,
                divergence_time=div_time, end_time=end_time, done=done,
                n_ticks=k_stop, T=T)


# --------------------------------------------------------------------------
# path task, fast frame loop
# --------------------------------------------------------------------------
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
# Below this the squares of the law's direction can underflow; the fast law
# leaves such blocks to the generic one (models.fixture._velocity_single).
_TINY = 1e-150
# ... and below this |f| and (1 - k_d) + k_d ||u|| keep D_g finite
_HUGE = 1e150


class _LawBlock:
    """Eq. (8) with eq. (11) on ``(2, n, B)`` force blocks, one direction
    held over the block: the operations of
    :func:`models.fixture._velocity_single` (component-first, same order)
    on preallocated buffers.

    Its degenerate-direction guards (``D_g = 0`` where ``||D_g||`` is below
    ``2 eps ||f|| ((1 - k_d) + k_d ||u||)``, zero-safe divisions) are
    settled for the whole block by one sufficient test: when every
    ``max_i |D_g_i|`` exceeds ``4 eps max ||f|| max((1 - k_d) + k_d ||u||)``
    and ``1e-150`` (no underflow of the squares), and both maxima are below
    ``1e150`` (finite, so ``D_g`` is finite), ``||D_g||`` (rounded) exceeds
    every zero threshold, the divisor ``max_i |D_g_i|`` is positive and the
    normalised norm is ``>= 1``: every guard is then the identity (NaN
    fails the comparisons).  A block that fails the test (never seen in
    practice) goes through ``_velocity_single`` itself.
    """

    def __init__(self, n, B, c, ct, kd):
        self.c, self.ct, self.kd = c, ct, kd
        self.k1 = 1.0 - kd  # as models.fixture._frame_terms
        # two (2, n, B) and two (n, B) work arrays, reused as the law goes
        self.p = np.empty((2, n, B))
        self.g = np.empty((2, n, B))
        self.a = np.empty((n, B))
        self.fn = np.empty((n, B))

    def __call__(self, f, terms, out, frames=1):
        """Velocities of the forces ``f`` (2, m, B) into ``out`` (2, m, B).

        ``terms = _frame_terms(D, u, k_d)`` of the block's direction, or with
        ``frames > 1`` the terms of ``frames`` consecutive frames of
        ``m / frames`` ticks each, stacked on a frame axis (``(2, frames,
        B)`` for ``D`` and ``<D> u``, ``(frames, B)`` for the last).
        """
        m = f.shape[1]
        n = m // frames
        p, g, a, fn = self.p[:, :m], self.g[:, :m], self.a[:m], self.fn[:m]
        du, uK, kb = terms[0], terms[1], terms[3]
        if frames == 1:
            du4, uK4, f4, p4, g4, a4 = du[:, None], uK[:, None], f, p, g, a
        else:  # (2, frames, n, B) views, the frame's terms broadcast over n
            B = f.shape[2]
            du4, uK4 = du[:, :, None], uK[:, :, None]
            f4, p4, g4 = (x.reshape(2, frames, n, B) for x in (f, p, g))
            a4 = a.reshape(frames, n, B)
        np.multiply(du4, f4, p4)
        np.add(p[0], p[1], a)                # D . f
        np.multiply(du4, a4, g4)             # [D] f
        np.multiply(self.k1, g, g)
        np.multiply(f, f, p)
        np.add(p[0], p[1], fn)
        np.sqrt(fn, fn)                      # ||f||
        np.multiply(self.kd, fn, a)
        np.multiply(a4, uK4, p4)
        np.add(g, p, g)                      # D_g, eq. (11)
        np.abs(g, p)
        np.maximum(p[0], p[1], out=a)          # max |D_g_i|
        fmax, kbmax = float(fn.max()), float(kb.max())
        thr = max(4.0 * _EPS * fmax * kbmax, _TINY)
        if not (fmax < _HUGE and kbmax < _HUGE and a.min() > thr):
            for i in range(frames):
                t = slice(i * n, (i + 1) * n)
                ti = (du[:, None], uK[:, None], terms[2], kb) if frames == 1 \
                    else (du[:, i, None], uK[:, i, None], terms[2], kb[i])
                out[:, t] = _velocity_single(f[:, t], ti[0], self.c, self.ct,
                                             self.kd, ti)
            return out
        np.divide(g, a, g)
        np.multiply(g, g, p)
        np.add(p[0], p[1], fn)
        np.sqrt(fn, fn)
        np.divide(g, fn, g)                  # unit D_g
        np.multiply(g, f, p)
        np.add(p[0], p[1], a)
        np.multiply(g, a, p)                 # [D_g] f
        np.subtract(f, p, out)
        np.multiply(out, self.ct, out)
        np.add(out, p, out)
        np.multiply(out, self.c, out)   # eq. (8)
        return out


class _SineClosest:
    """:meth:`models.tasks.SinePath._solve` for the simulator's frame loop:
    the same operations in the same order (so the same bits), with fewer
    numpy calls.

    The certificate of a unique root (``bound < 1`` of ``_solve``) is first
    tried for the whole batch at once with an upper bound of every member's
    ``bound`` (``A k^2 (max |dy1| + 2 A k max r1)``, the two ``min(., 1)``
    factors replaced by 1, with a relative margin of 1e-9 for rounding); the
    Halley iteration then skips, for a step where every member lands inside
    its bracket and within the step tolerance, the members' masks, and is
    otherwise ``SinePath._halley`` verbatim.  A batch whose upper bound
    fails is solved by ``SinePath._solve`` itself.
    """

    def __init__(self, geom, tol, max_iter=100):
        self.geom, self.tol, self.max_iter = geom, tol, max_iter
        A, k = geom.amplitude, geom.wavenumber
        self.A, self.k = A, k
        self.Ak, self.Ak2, self.Ak3 = A * k, A * k * k, A * k ** 3
        self.Akk, self.A2k, self.A3 = A * k * k, 2.0 * A * k, 3.0 * A
        self.small = math.sqrt(tol * geom.wavelength)

    def __call__(self, px, py, x1):
        A, k = self.A, self.k
        kx1 = k * x1
        s1 = np.sin(kx1)
        dy1 = A * s1
        dy1 -= py
        dx1 = x1 - px
        r1 = dx1 * dx1
        r1 += dy1 * dy1
        np.sqrt(r1, r1)
        # every member's bound < 1 (see SinePath.closest)
        dym = max(float(dy1.max()), -float(dy1.min()))
        upper = self.Akk * (dym + self.A2k * float(r1.max())) * (1.0 + 1e-9)
        if not upper < 1.0 - 1e-9:
            return self.geom._solve(px, py, x1, self.tol)
        lo, hi = px - r1, px + r1
        c1 = np.cos(kx1)
        with np.errstate(divide="ignore", invalid="ignore"):
            x, sx, cx = self._halley(px, py, lo, hi, x1, s1, c1, dy1, dx1)
        slope = self.Ak * cx
        tx = slope * slope
        tx += 1.0
        np.sqrt(tx, tx)
        np.divide(1.0, tx, tx)
        ty = slope * tx
        sy = A * sx
        err = py - sy
        err *= tx
        e2 = px - x
        e2 *= ty
        err -= e2
        return x, x.copy(), sy, tx, ty, err

    def _halley(self, px, py, a, b, x, s, c, dy0=None, dx0=None):
        # dy0 = A s - py and dx0 = x - px at the start, if already known
        # (dx0 is overwritten)
        A, k, Ak, Ak2, Ak3, A3 = self.A, self.k, self.Ak, self.Ak2, self.Ak3, self.A3
        small, tol = self.small, self.tol
        done = None  # no member done yet
        any_done = False
        xe, se, ce = x, s, c
        for it in range(self.max_iter):
            if it:
                kx = k * x
                s, c = np.sin(kx), np.cos(kx)
                if any_done:  # the evaluation at which each member converged
                    xe = np.where(done, xe, x)
                    se = np.where(done, se, s)
                    ce = np.where(done, ce, c)
                else:
                    xe, se, ce = x, s, c
            akc = Ak * c
            if it == 0 and dy0 is not None:
                dy, phi = dy0, dx0
            else:
                dy = A * s
                dy -= py
                phi = x - px
            t = akc * dy
            phi += t
            dphi = np.multiply(akc, akc)
            dphi += 1.0
            np.multiply(Ak2, s, t)
            t *= dy
            dphi -= t
            # ddphi = -(Ak3 c)(3 A s + dy); phi ddphi enters the
            # denominator as + phi (Ak3 c)(3 A s + dy) (sign flips are exact)
            q = A3 * s
            q += dy
            np.multiply(Ak3, c, t)
            q *= t
            q *= phi
            a = np.where(phi < 0.0, x, a)
            b = np.where(phi > 0.0, x, b)
            num = 2.0 * phi
            num *= dphi
            den = 2.0 * dphi
            den *= dphi
            den += q
            num /= den
            xn = x - num
            ok = xn >= a
            ok &= xn <= b
            step = xn - x
            if ok.all():
                if float(step.max()) <= small and float(step.min()) >= -small:
                    conv = None  # every member converged
                else:
                    np.abs(step, step)
                    conv = step <= small
                    conv |= (b - a) <= tol
                xnew = xn
            else:
                np.abs(step, step)
                conv = step <= small
                conv &= ok
                conv |= (b - a) <= tol
                mid = a + b
                mid *= 0.5
                xnew = np.where(ok, xn, mid)
            x = np.where(done, x, xnew) if any_done else xnew
            if conv is None:
                break
            done = conv if done is None else (done | conv)
            if done.all():
                break
            any_done = bool(done.any())
        # sin and cos at the final x from the last evaluation at xe
        bb = x - xe
        bb *= k
        b2 = bb * bb
        cb = b2 / 24.0
        np.subtract(0.5, cb, cb)
        cb *= b2
        np.subtract(1.0, cb, cb)
        sb = b2 / 6.0
        np.subtract(1.0, sb, sb)
        sb *= bb
        sf = se * cb
        t = ce * sb
        sf += t
        cf = ce * cb
        np.multiply(se, sb, t)
        cf -= t
        if float(bb.max()) > 1e-3 or float(bb.min()) < -1e-3:
            far = np.abs(bb) > 1e-3
            sf = np.where(far, np.sin(k * x), sf)
            cf = np.where(far, np.cos(k * x), cf)
        return x, sf, cf


class _FrameTerms:
    """:func:`models.fixture._frame_terms` of a frame's direction ``D``
    (2, B) and error vector ``u`` (2, B) on preallocated buffers (the same
    operations; valid until the next call).  The zero-safe divisions of
    ``unit(D)`` are the identity when every ``max_i |D_i|`` is positive and
    finite (the normalised norm is then ``>= 1``); otherwise the call goes to
    ``_frame_terms`` itself."""

    def __init__(self, B, k_d, du=None, uK=None, kb=None):
        # B: the batch shape, an int or a tuple ((frames, B) for the terms
        # of several frames at once; the gains broadcast over the last axis)
        shape = (B,) if isinstance(B, numbers.Integral) else tuple(B)
        self.kd, self.k1 = k_d, 1.0 - k_d
        self.p = np.empty((2,) + shape)
        self.du = np.empty((2,) + shape) if du is None else du
        self.uK = np.empty((2,) + shape) if uK is None else uK
        self.kb = np.empty(shape) if kb is None else kb
        self.amax, self.nrm, self.dot = (np.empty(shape) for _ in range(3))

    def __call__(self, D, u):
        p, du = self.p, self.du
        np.abs(D, p)
        amax = np.maximum(p[0], p[1], out=self.amax)
        if not (amax.min() > 0.0 and amax.max() < math.inf):
            r = _frame_terms(D, u, self.kd)
            self.du[...], self.uK[...], self.kb[...] = r[0], r[1], r[3]
            return self.du, self.uK, self.k1, self.kb
        np.divide(D, amax, du)
        np.multiply(du, du, p)
        nrm = np.add(p[0], p[1], self.nrm)
        np.sqrt(nrm, nrm)
        np.divide(du, nrm, du)               # unit D
        np.multiply(du, u, p)
        dot = np.add(p[0], p[1], self.dot)
        uK = np.multiply(du, dot, self.uK)
        np.subtract(u, uK, uK)               # <D> u
        np.multiply(u, u, p)
        kb = np.add(p[0], p[1], self.kb)
        np.sqrt(kb, kb)
        np.multiply(self.kd, kb, kb)
        np.add(self.k1, kb, kb)              # (1 - k_d) + k_d ||u||
        return du, uK, self.k1, kb


class _PushSignal:
    """:meth:`models.users._HumanSignals.next_push` (the same operations)
    on preallocated buffers; the returned push is valid until the next
    call."""

    def __init__(self, sig):
        self.var = sig.model.push_variation
        self.coef = self.var * math.sqrt(2.0 / 3.0)
        self.force = sig.force
        self.x, self.x1 = sig._px.copy(), sig._px1.copy()
        self.c2 = sig._pc2
        self.spare = np.empty_like(self.x)
        self.out = np.empty_like(self.force)

    def __call__(self):
        if self.var == 0:
            return self.force
        x, out = self.x, self.out
        np.add(x[0], x[1], out)
        out += x[2]                              # sum of the three sinusoids
        new = np.multiply(self.c2, self.x1, self.spare)
        new -= x
        self.x, self.x1, self.spare = self.x1, new, x
        np.multiply(self.coef, out, out)
        out += 1.0
        np.maximum(out, 0.0, out=out)
        return np.multiply(self.force, out, out)


class _PairInputs:
    """The inputs of a two-frame law block of :func:`_run_path_frames`
    (the displayed operator's forces and the fixture terms of both frames),
    built with the per-frame operations of its one-frame loop on arrays
    that stack the two frames (``(2, 2, B)``: component, frame, member), so
    with half the numpy calls and bitwise the same numbers.

    Within a full frame the displayed error changes once, ``dh mod N``
    ticks in (``_display_force``), so each frame splits into the same two
    sub-blocks ``[0, r)`` and ``[r, N)`` (one when ``r = 0``).
    """

    def __init__(self, B, N, dh, kd, Kh, s_err, trem, ta, tb):
        self.N, self.dh, self.Kh, self.s_err, self.trem = N, dh, Kh, s_err, trem
        self.ta, self.tb = ta[:N], tb[:N]
        self.taN, self.tbN, self.taN1, self.tbN1 = ta[N], tb[N], ta[N + 1], tb[N + 1]
        r = dh % N
        self.subs = ((0, r), (r, N)) if r else ((0, N),)
        self.Dt, self.u, self.pD, self.fb = (np.empty((2, 2, B)) for _ in range(4))
        self.ef, self.w, self.eh, self.mh = (np.empty((2, B)) for _ in range(4))
        self.C2, self.S2 = np.empty((2, 2, B)), np.empty((2, 2, B))
        self.DU, self.UK, self.KB = np.empty((2, 2, B)), np.empty((2, 2, B)), \
            np.empty((2, B))
        self.terms = _FrameTerms((2, B), kd, self.DU, self.UK, self.KB)

    @staticmethod
    def _frames(x, N):
        """``x[:, :2 N]`` (2, 2 N, B) as a (2, 2, N, B) view (never a copy)."""
        v = x[:, :2 * N].reshape(x.shape[0], 2, N, x.shape[2])
        if not np.shares_memory(v, x):
            raise RuntimeError("two-frame view of a block is a copy")
        return v

    def __call__(self, k, j, L, ring_t, ring_e, R, pre_t, next_push, S, C,
                 tblk, tb2, fblk):
        """Fill ``fblk[:, :2 N]`` with the forces of frames ``j``, ``j + 1``
        (ticks ``k .. k + 2 N - 1``) and the terms with their fixture
        inputs; returns the tremor state after the block."""
        N, dh, Dt, ef = self.N, self.dh, self.Dt, self.ef
        for i in range(2):
            jf = j + i - L
            if jf >= 0:
                Dt[:, i] = ring_t[jf % R]
                ef[i] = ring_e[jf % R]
            else:
                Dt[:, i] = pre_t
                ef[i] = 0.0
        # u = s (closest - tool) = -s e n, n = (-ty, tx)
        w, u = self.w, self.u
        np.multiply(self.s_err, ef, w)
        np.multiply(w, Dt[1], u[0])
        np.multiply(w, Dt[0], u[1])
        np.negative(u[1], u[1])
        self.terms(Dt, u)
        pD = self.pD
        np.multiply(next_push(), Dt[:, 0], pD[:, 0])
        np.multiply(next_push(), Dt[:, 1], pD[:, 1])
        f4 = self._frames(fblk, N)
        if self.trem:
            t4, t24 = self._frames(tblk, N), self._frames(tb2, N)
            C2, S2 = self.C2, self.S2
            C2[:, 0], S2[:, 0] = C, S
            S, C = (self.taN * C - self.tbN * S, self.taN1 * C - self.tbN1 * S)
            C2[:, 1], S2[:, 1] = C, S
            np.multiply(self.ta, C2[:, :, None], t4)
            np.multiply(self.tb, S2[:, :, None], t24)
            np.subtract(t4, t24, t4)
            S, C = (self.taN * C - self.tbN * S, self.taN1 * C - self.tbN1 * S)
        eh, mh, fb = self.eh, self.mh, self.fb
        for q0, q1 in self.subs:
            # as _display_force: push along the displayed tangent, -K_h e
            # along its normal, e displayed d_h ticks earlier
            for i in range(2):
                kk = k + i * N + q0
                jh = (kk - dh) // N - L
                if kk >= dh and jh >= 0:
                    eh[i] = ring_e[jh % R]
                else:
                    eh[i] = 0.0
            np.multiply(self.Kh, eh, mh)
            np.multiply(mh, Dt[1], fb[0])
            fb[0] += pD[0]
            np.multiply(mh, Dt[0], fb[1])
            np.subtract(pD[1], fb[1], fb[1])
            if self.trem:
                np.add(fb[:, :, None], t4[:, :, q0:q1], f4[:, :, q0:q1])
            else:
                f4[:, :, q0:q1] = fb[:, :, None]
        return S, C


def _run_path_frames(geom, sensor, user, human, P, timing, n_ticks, stride,
                     bound, rngs, member_rng, bar):
    """:func:`_run_path` one camera frame at a time (see ``_FAST_PATH``).

    With a sensor latency of ``L >= 1`` frames, the fixture inputs of frame
    ``j + 1`` (the measurement of frame ``j + 1 - L``) and the displayed
    error are known at the start of frame ``j``, so the operator's law runs
    over two frames at once (fewer, larger numpy calls; :class:`_PairInputs`
    builds its inputs).  Then the motion of the block's second frame is
    known before that frame is measured, so its measurement and the next
    frame's are one closest-point search of ``2 B`` points (the guesses of
    two frames back, :func:`_guess`); a member that stops at the first of
    the two has its next position and measurement done again.  Everything
    is bitwise the one-frame-at-a-time loop (tests: the generic tick loop).
    """
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    B = P["c"].size
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    tol = _TOL_FACTOR * getattr(geom, "wavelength", 1.0)
    is_human = user == "human"
    noisy = sensor.noise > 0 or sensor.resolution > 0
    sx0, sy0 = (float(v) for v in geom.point(geom.start))
    tx0, ty0 = (float(v) for v in geom.tangent(geom.start))
    e0 = P["initial_error"]
    pos = np.empty((2, B))
    pos[0] = sx0 - ty0 * e0
    pos[1] = sy0 + tx0 * e0
    start_cp = tuple(np.full(B, v) for v in (geom.start, sx0, sy0, tx0, ty0)) \
        + (np.zeros(B),)
    R = L + dh // N + 3
    ring_t = np.empty((R, 2, B))
    ring_e = np.empty((R, B))
    pre_t = np.empty((2, B))
    pre_t[0], pre_t[1] = tx0, ty0
    zeroB = np.zeros(B)
    cam_cp = true_cp = start_cp
    cam_back = (start_cp, start_cp)  # the closest points of frames j - 2, j - 1
    if isinstance(geom, SinePath):
        sine = _SineClosest(geom, tol)

        def closest(px, py, guess):
            return sine(px, py, guess)
    else:
        def closest(px, py, guess):
            return _path_closest(geom, px, py, guess, tol)
    M = 2 if is_human and L >= 1 else 1  # frames per law block
    frame_terms = _FrameTerms(B, kd)  # of a one-frame block
    if is_human:
        sig = _HumanSignals(human, F, 2, T, rngs, member_rng)
        sig.start_push(N * T)
        trem = human.tremor > 0
        S, C = sig.trem_x0.copy(), sig.trem_x1.copy()
        ta, tb = sig.tremor_tables(N)
        law = _LawBlock(M * N, B, c, ct, kd)
        next_push = _PushSignal(sig)
        pD = np.empty((2, B))
        f_base = np.empty((2, B))
        m_h = np.empty(B)
        tblk, tb2 = law.g, law.p  # free until the law runs
    if M == 2:  # the inputs of a two-frame block, built for both at once
        pair = _PairInputs(B, N, dh, kd, Kh, s_err, trem, ta, tb)
    chunk = N * max(1, 2048 // N)
    noise = cam_noise = None
    # applied velocities: V[:, :d] the last d commands before the block,
    # V[:, d:] the block's
    V = np.zeros((2, d + M * N, B))
    fblk = V[:, d:]  # the block's forces, then (in place) its velocities
    frec = flast = None
    acc = np.empty((N + 1, 2, B))
    active = np.ones(B, dtype=bool)
    all_active = True
    diverged = np.zeros(B, dtype=bool)
    div_time = np.full(B, np.inf)
    done = np.zeros(B, dtype=bool)
    end_time = np.full(B, np.nan)
    prev_s = np.full(B, geom.start)
    end = geom.end
    rec = _Recorder(n_ticks, stride, B, 2, 2, pad=1)
    u = np.empty((2, B))
    w = np.empty(B)
    f = np.zeros((2, B))
    k_stop = n_ticks
    k = 0
    o = 0         # offset of this frame in its law block (ticks)
    n_blk = 0     # ticks of the current law block
    # measurements of two frames in one search (the second frame of a
    # two-frame block and the next); not with a noisy camera, whose
    # measurement and recorded true error are separate searches
    pair_ok = M == 2 and not noisy
    pending = None  # the next frame's closest point, if already solved
    pos_next = None

    def advance(pos, o, n, mask):
        """The position after ticks ``o .. o + n - 1`` of the block's applied
        velocities (times ``mask``, the active members, if given)."""
        va = V[:, o:o + n]
        if mask is not None:
            va = va * mask
        acc[0] = pos
        np.multiply(T, va.transpose(1, 0, 2), acc[1:n + 1])
        return np.add.reduce(acc[:n + 1], axis=0)

    while True:
        if k % chunk == 0 and k < n_ticks:
            K = min(chunk, n_ticks - k)
            k0 = k
            if is_human:
                noise = sig.noise_chunk(K)
            if sensor.noise > 0:
                nf = K // N + 1
                cam_noise = np.stack([g.standard_normal((nf, 2)) for g in rngs],
                                     axis=-1)[..., member_rng] * sensor.noise
        if k % N:  # the run ends between frames (as _run_path: the last
            # record keeps the error of the last frame)
            rec.add(k * T, pos, f, true_cp[5], true_cp[0])
            k_stop = k
            break
        j = k // N
        paired = False
        if pending is not None:  # measured with the previous frame
            cam_cp, pending = pending, None
        elif pair_ok and o == N and n_blk == 2 * N:
            # the second frame of a two-frame block: its motion is known
            # (the block's velocities), so this frame's and the next
            # frame's measurements are one search (the guesses of the two
            # frames back, as _guess; the same numbers, half the calls)
            paired = True
            pos_next = advance(pos, o, N, None if all_active else active)
            g1 = _guess(cam_back[0], pos[0], pos[1])
            g2 = _guess(cam_back[1], pos_next[0], pos_next[1])
            both = closest(np.concatenate([pos[0], pos_next[0]]),
                           np.concatenate([pos[1], pos_next[1]]),
                           np.concatenate([g1, g2]))
            cam_cp = tuple(x[:B] for x in both)
            pending = tuple(x[B:] for x in both)
        else:
            mx, my = _camera_reading(sensor, pos, cam_noise, (k - k0) // N)
            cam_cp = closest(mx, my, _guess(cam_back[0], mx, my))
        cam_back = (cam_back[1], cam_cp)
        slot = j % R
        ring_t[slot, 0], ring_t[slot, 1] = cam_cp[3], cam_cp[4]
        ring_e[slot] = cam_cp[5]
        # divergence and end point (on the measurement); nothing to do
        # when every member is active, within the bound and before the end
        e_now, s_now = cam_cp[5], cam_cp[0]
        if not (all_active and e_now.max() <= bound and e_now.min() >= -bound
                and s_now.max() < end):
            newly_div = active & ~(np.abs(e_now) <= bound)
            if newly_div.any():
                diverged |= newly_div
                div_time[newly_div] = k * T
            newly_end = active & ~newly_div & (s_now >= end)
            if newly_end.any():
                ds = s_now - prev_s
                frac = np.divide(end - prev_s, ds, out=np.ones(B), where=ds > 0)
                frac = np.clip(frac, 0.0, 1.0)
                t_cross = (k - N) * T + frac * N * T if k > 0 else 0.0
                end_time[newly_end] = np.broadcast_to(t_cross, B)[newly_end]
                done |= newly_end
            if newly_div.any() or newly_end.any():
                active = ~(diverged | done)
                all_active = bool(active.all())
                if paired:  # members stopped here do not move in this
                    # frame: the next frame's position and measurement again
                    pos_next = advance(pos, o, N, active)
                    pending = closest(pos_next[0], pos_next[1],
                                      _guess(cam_back[0], pos_next[0], pos_next[1]))
        prev_s = s_now
        if o == 0 and k == n_ticks and not is_human:  # the last record's force
            f = F * (ring_t[(j - L) % R] if j >= L else pre_t)
        elif o == 0 and k < n_ticks:  # a new law block: its frames' inputs
            n = min(N, n_ticks - k)
            frames = 2 if (M == 2 and n_ticks - k >= 2 * N
                           and (k + N) % chunk) else 1
            n_blk = frames * N if frames == 2 else n
            if frames == 2:
                S, C = pair(k, j, L, ring_t, ring_e, R, pre_t, next_push,
                            S, C, tblk, tb2, fblk)
            else:  # one frame (its first n ticks)
                jf = j - L
                if jf >= 0:
                    Dt = ring_t[jf % R]
                    ef = ring_e[jf % R]
                else:
                    Dt, ef = pre_t, zeroB
                # u = s (closest - tool) = -s e n, n = (-ty, tx)
                np.multiply(s_err, ef, w)
                np.multiply(w, Dt[1], u[0])
                np.multiply(w, Dt[0], u[1])
                np.negative(u[1], u[1])
                terms = frame_terms(Dt, u)
            if not is_human:
                f = F * Dt
                v_frame = _velocity_single(f, Dt, c, ct, kd, terms)
            elif frames == 1:  # the operator's forces over the frame
                np.multiply(next_push(), Dt, pD)
                if trem:
                    np.multiply(ta[:n], C[:, None], tblk[:, :n])
                    np.multiply(tb[:n], S[:, None], tb2[:, :n])
                    np.subtract(tblk[:, :n], tb2[:, :n], tblk[:, :n])
                    S, C = (ta[n] * C - tb[n] * S, ta[n + 1] * C - tb[n + 1] * S)
                q = 0
                while q < n:  # the displayed error changes where k - d_h = 0 mod N
                    kk = k + q
                    # as _display_force: push along the displayed tangent,
                    # -K_h e along its normal, e displayed d_h ticks earlier
                    jh = (kk - dh) // N - L
                    eh = ring_e[jh % R] if (kk >= dh and jh >= 0) else zeroB
                    np.multiply(Kh, eh, m_h)
                    np.multiply(m_h, Dt[1], f_base[0])
                    f_base[0] += pD[0]
                    np.multiply(m_h, Dt[0], f_base[1])
                    np.subtract(pD[1], f_base[1], f_base[1])
                    q_end = min(n, q + ((dh - kk - 1) % N) + 1)
                    if trem:
                        np.add(f_base[:, None], tblk[:, q:q_end], fblk[:, q:q_end])
                    else:
                        fblk[:, q:q_end] = f_base[:, None]
                    q = q_end
            if is_human:
                fb = fblk[:, :n_blk]
                if noise is not None:
                    fb += noise[k - k0:k - k0 + n_blk].transpose(1, 0, 2)
                # the forces to record: each frame's first and last
                frec = fb[:, ::N].copy()
                flast = fb[:, n_blk - 1 - (frames - 1) * N::N].copy()
                if frames == 2:
                    law(fb, (pair.DU, pair.UK, pair.terms.k1, pair.KB), fb,
                        frames=2)
                else:
                    law(fb, terms, fb)
            else:
                V[:, d:d + n_blk] = v_frame[:, None]
        recording = k % stride == 0
        if recording and noisy:
            true_cp = closest(pos[0], pos[1], _guess(true_cp, pos[0], pos[1]))
        else:
            true_cp = cam_cp
        if k == n_ticks or not active.any():
            rec.add(k * T, pos, f, true_cp[5], true_cp[0])
            k_stop = k
            break
        n = min(N, n_blk - o)
        if recording:
            rec.add(k * T, pos, frec[:, o // N] if is_human else f,
                    true_cp[5], true_cp[0])
        pos = pos_next if paired else advance(pos, o, n,
                                               None if all_active else active)
        if is_human:
            f = flast[:, o // N]
        o += n
        if o == n_blk:  # the block is applied: keep its last d commands
            if d:
                V[:, :d] = V[:, n_blk:n_blk + d]
            o = 0
        if bar is not None:
            bar.update(n)
        k += n
    time_, states, forces, errors, s_rec = rec.arrays()
    tool = rec.padded()  # (x, y, 0); states is a view of it
    return dict(time=time_, states=states, tool=tool, forces=forces,
                errors=errors, s=s_rec, diverged=diverged,
                divergence_time=div_time, end_time=end_time, done=done,
                n_ticks=k_stop, T=T)


# --------------------------------------------------------------------------
# RCM task
# --------------------------------------------------------------------------
def _rotation_step(t1, t2, t3, w, T):
    """Euler angles after the exact rotation ``exp(T [w]x)`` (base frame)."""
    R = euler_xyz_matrix(t1, t2, t3)                      # (B, 3, 3)
    wn = np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
    th = wn * T
    safe = wn > 0
    ax = np.where(safe, w / np.where(safe, wn, 1.0), 0.0)  # (3, B)
    K = np.zeros((wn.size, 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -ax[2], ax[1]
    K[:, 1, 0], K[:, 1, 2] = ax[2], -ax[0]
    K[:, 2, 0], K[:, 2, 1] = -ax[1], ax[0]
    Rs = np.eye(3) + np.sin(th)[:, None, None] * K \
        + (1.0 - np.cos(th))[:, None, None] * (K @ K)      # Rodrigues
    n1, n2, n3 = euler_xyz_from_matrix(Rs @ R)

    def unwrap(new, old):
        return old + (new - old + math.pi) % (2 * math.pi) - math.pi

    return unwrap(n1, t1), n2, unwrap(n3, t3)


def _run_rcm(cone, robot, sensor, user, human, P, timing, n_ticks, stride,
             bound, rngs, member_rng, bar, n_rev):
    T, d, N, L, dh = (timing[k] for k in ("T", "d", "N", "L", "dh"))
    B = P["c"].size
    c, ct, kd, F, Kh = P["c"], P["c_tau"], P["k_d"], P["force"], P["human_gain"]
    s_err = sensor.error_scale
    is_human = user == "human"
    sees_true = is_human and human.sees == "true"
    arm = is_human and human.has_arm
    q0 = cone.initial_joints(P["initial_error"])
    t1, t2, t3 = q0[:, 3].copy(), q0[:, 4].copy(), q0[:, 5].copy()
    noisy = sensor.noise > 0 or sensor.resolution > 0
    Dt = np.zeros((3, B))
    Dt[2] = 1.0  # eq. (12), base z (the tool-frame form eq. (13) rotates
    # D, u and f alike, which leaves the law's output unchanged up to R_xyz)
    R = L + dh // N + 3
    ring_u = np.zeros((R, 3, B))
    ring_e = np.zeros((R, B))
    ring_phi = np.zeros((R, 3, B))
    zero3 = np.zeros((3, B))
    zeroB = np.zeros(B)
    sig = _HumanSignals(human, F, 3, T, rngs, member_rng) if is_human else None
    if is_human:
        sig.start_push(N * T)  # the push magnitude changes at the frame rate
    if is_human:
        trem = human.tremor > 0
        S, C = sig.trem_x0.copy(), sig.trem_x1.copy()  # tremor x[k], x[k+1]
        true_ring_e = np.zeros((dh + 1, B))
        e_hist = None
        lever2 = human.lever_arm ** 2
    chunk = N * max(1, 2048 // N)
    noise = None
    enc_noise = None
    vbuf = np.zeros((d + 1, 3, B))
    alpha = robot.lag_alpha
    vlag = np.zeros((3, B)) if alpha < 1.0 else None
    joint_hold = robot.joint_hold == "joint"
    active = np.ones(B, dtype=bool)
    all_active = True
    diverged = np.zeros(B, dtype=bool)
    div_time = np.full(B, np.inf)
    done = np.zeros(B, dtype=bool)
    end_time = np.full(B, np.nan)
    az_total = np.zeros(B)
    z = tool_axis(t1, t2)
    az_prev = np.arctan2(z[1], z[0])
    rho0 = np.hypot(z[0], z[1])
    ephi0 = np.zeros((3, B))  # azimuthal direction at the start
    ephi0[0] = np.where(rho0 > 0, -z[1] / np.where(rho0 > 0, rho0, 1.0), 0.0)
    ephi0[1] = np.where(rho0 > 0, z[0] / np.where(rho0 > 0, rho0, 1.0), 1.0)
    target = None if n_rev is None else 2.0 * math.pi * n_rev
    rec = _Recorder(n_ticks, stride, B, 6, 3)
    state6 = np.zeros((6, B))
    f = np.zeros((3, B))
    fb = np.zeros((3, B))
    v_frame = None
    terms = None
    k_stop = n_ticks
    for k in range(n_ticks + 1):
        zx, zy, zz = tool_axis(t1, t2)
        e_true = cone.cone_error(zx, zy, zz)
        rho = np.hypot(zx, zy)
        okr = rho > 0
        ephi = np.zeros((3, B))  # azimuthal unit vector e_z x e_r
        ephi[0] = np.where(okr, -zy / np.where(okr, rho, 1.0), 0.0)
        ephi[1] = np.where(okr, zx / np.where(okr, rho, 1.0), 1.0)
        # revolutions, divergence
        az = np.arctan2(zy, zx)
        az_total += (az - az_prev + math.pi) % (2 * math.pi) - math.pi
        az_prev = az
        bad = active & ~((np.abs(e_true) <= bound) & (np.abs(np.cos(t2)) >= 1e-3))
        changed = False
        if bad.any():
            diverged |= bad
            div_time[bad] = k * T
            changed = True
        if target is not None:
            fin = active & ~bad & (np.abs(az_total) >= target)
            if fin.any():
                done |= fin
                end_time[fin] = k * T
                changed = True
        if changed:
            active = ~(diverged | done)
            all_active = bool(active.all())
        if k % chunk == 0 and k < n_ticks:
            K = min(chunk, n_ticks - k)
            k0 = k
            if is_human:
                noise = sig.noise_chunk(K)
            if sensor.noise > 0:
                nf = K // N + 1  # frames in the chunk, and the last tick
                enc_noise = np.stack([g.standard_normal((nf, 2)) for g in rngs],
                                     axis=-1)[..., member_rng] * sensor.noise
        frame = k % N == 0
        if frame:
            j = k // N
            if noisy:
                m1, m2 = t1, t2
                if sensor.noise > 0:
                    nz = enc_noise[(k - k0) // N]
                    m1, m2 = m1 + nz[0], m2 + nz[1]
                m1, m2 = sensor.quantise(m1), sensor.quantise(m2)
                mz = tool_axis(m1, m2)
                em = cone.cone_error(*mz)
                mrho = np.hypot(mz[0], mz[1])
                ok = mrho > 0
                mphi = np.zeros((3, B))
                mphi[0] = np.where(ok, -mz[1] / np.where(ok, mrho, 1.0), 0.0)
                mphi[1] = np.where(ok, mz[0] / np.where(ok, mrho, 1.0), 1.0)
            else:
                mz, em, mphi = (zx, zy, zz), e_true, ephi
            slot = j % R
            ring_u[slot] = cone.error_vector(*mz)  # eq. (16): z x n
            ring_u[slot] *= s_err
            ring_e[slot] = em
            ring_phi[slot] = mphi
            jf = j - L
            u = ring_u[jf % R] if jf >= 0 else zero3
            terms = _frame_terms(Dt, u, kd)
            if is_human:
                push = sig.next_push()
            else:
                f = F * Dt  # perfect user: F about the cone axis
                v_frame = _velocity_single(f, Dt, c, ct, kd, terms)
        if k == n_ticks or not active.any():
            state6[3], state6[4], state6[5] = t1, t2, t3
            rec.add(k * T, state6, f, e_true, az_total)
            k_stop = k
            break
        if is_human:
            # push about the cone axis; corrective torque -K_h e about the
            # azimuthal direction seen now, e the error seen d_h ticks earlier
            if sees_true:
                slot = k % (dh + 1)
                true_ring_e[slot] = e_true
                eh = true_ring_e[(k - dh) % (dh + 1)] if k >= dh else zeroB
                fb = (-Kh * eh) * ephi
            elif frame or (k - dh) % N == 0:
                jh = (k - dh) // N - L
                eh = ring_e[jh % R] if (k >= dh and jh >= 0) else zeroB
                jf = k // N - L
                fb = (-Kh * eh) * (ring_phi[jf % R] if jf >= 0 else ephi0)
            f = push * Dt + fb
            if trem:
                f = f + S
                S, C = C, sig.trem_c2 * C - S
            if noise is not None:
                f = f + noise[k - k0]
            if arm:
                if e_hist is None:
                    e_hist = (e_true.copy(), e_true.copy())
                e1, e2 = e_hist
                fa = -lever2 * (human.arm_mass * (e_true - 2.0 * e1 + e2) / (T * T)
                                + human.arm_damping * (e_true - e1) / T
                                + human.arm_stiffness * e_true)
                e_hist = (e_true.copy(), e1)
                f = f + fa * ephi
            v = _velocity_single(f, Dt, c, ct, kd, terms)
        else:
            v = v_frame
        if k % stride == 0:
            state6[3], state6[4], state6[5] = t1, t2, t3
            rec.add(k * T, state6, f, e_true, az_total)
        if d:
            vbuf[k % (d + 1)] = v
            va = vbuf[(k + 1) % (d + 1)]
        else:
            va = v
        if vlag is not None:
            vlag += alpha * (va - vlag)
            va = vlag
        if not all_active:
            va = va * active
        if joint_hold:
            r1, r2, r3 = euler_xyz_rates(t1, t2, va[0], va[1], va[2])
            t1 = t1 + T * r1
            t2 = t2 + T * r2
            t3 = t3 + T * r3
        else:
            t1, t2, t3 = _rotation_step(t1, t2, t3, va, T)
        if bar is not None and k % 256 == 255:
            bar.update(256)
    if bar is not None:
        bar.update(k_stop - bar.n)
    time_, states, forces, errors, az_rec = rec.arrays()
    tool = np.stack(tool_axis(states[..., 3], states[..., 4]), axis=-1)
    return dict(time=time_, states=states, tool=tool, forces=forces,
                errors=errors, azimuth=az_rec, diverged=diverged,
                divergence_time=div_time, end_time=end_time, done=done,
                n_ticks=k_stop, T=T)


# --------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------
def _arc_increments(geom, s, panels, out=None, rows=32):
    """``|geom.arc_increments(s, panels)|`` computed ``rows`` intervals at a
    time (elementwise, so the same numbers; the temporaries stay in cache)."""
    n = s.shape[0]
    if out is None:
        out = np.empty((n - 1,) + s.shape[1:])
    for r0 in range(0, n - 1, rows):
        r1 = min(r0 + rows, n - 1)
        np.abs(geom.arc_increments(s[r0:r1 + 1], panels), out=out[r0:r1])
    return out


def _simpson_panels(geom, s, rows=64):
    """``geom.simpson_panels(s)`` from ``rows`` intervals at a time: the
    panels grow monotonically with the widest interval, so the largest
    count over the chunks is the count of the whole."""
    n = s.shape[0]
    out = None
    for r0 in range(0, max(n - 1, 1), rows):
        p = geom.simpson_panels(s[r0:min(r0 + rows, n - 1) + 1])
        out = p if out is None else np.maximum(out, p)
    return out


def _metrics(task, geom, raw, e0, n_rev):
    # Arrays are (n records, B members).  Sums run along axis 0, which numpy
    # accumulates record by record (in order) for every column when B >= 2;
    # a single member is padded to two columns so that it is summed the same
    # way, and a member's metrics do not depend on its batch (bitwise).
    t = raw["time"]
    err = np.abs(raw["errors"])
    n, B = err.shape
    pad = B == 1

    def cols(x):
        return np.concatenate([x, x], axis=1) if pad else x

    def unpad(x):
        return x[:1] if pad else x

    err2 = cols(err)
    stop = np.where(raw["diverged"], raw["divergence_time"], np.inf)
    if task == "path" or n_rev is not None:
        stop = np.where(raw["done"], np.minimum(stop, raw["end_time"]), stop)
    # records up to the stop time, plus the first record at/after it
    t_last = t[-1] if n else 0.0
    stop_eff = np.minimum(stop, t_last)
    idx_last = np.searchsorted(t, stop_eff - 1e-12, side="left")
    idx_last = np.clip(idx_last, 0, n - 1)
    il2 = cols(idx_last[None, :])[0]
    rows = np.arange(n)[:, None]
    # every member valid to the last record (no stop): the masks below are
    # all True and the masked arrays are the arrays themselves (the same
    # values in the same layout, so the same reductions)
    full = bool(np.all(idx_last == n - 1))
    valid = True if full else rows <= il2[None, :]   # (n, B)
    cnt = np.full(B + pad, n) if full else valid.sum(axis=0)
    e_valid = err2 if full else np.where(valid, err2, 0.0)
    mean = unpad(e_valid.sum(axis=0) / cnt)
    rms = unpad(np.sqrt((e_valid * e_valid).sum(axis=0) / cnt))
    mx = unpad(e_valid.max(axis=0))
    final = err[idx_last, np.arange(B)]
    # growth over the last quarter of the valid window
    if full:  # (|e| >= 0: the zeros of the masked maxima never win)
        late = unpad(err2[math.floor(0.75 * (n - 1)):].max(axis=0))
        early = unpad(err2[:max(math.ceil(0.25 * (n - 1)), 0) + 1].max(axis=0))
    else:
        q_start = np.floor(0.75 * il2).astype(int)
        late = unpad(np.where((rows >= q_start[None, :]) & valid, err2,
                              0.0).max(axis=0))
        early_end = np.maximum(np.ceil(0.25 * il2).astype(int), 0)
        early = unpad(np.where(rows <= early_end[None, :], err2, 0.0).max(axis=0))
    ref = np.where(np.abs(e0) > 0, np.abs(e0), early)
    ref = np.maximum(ref, 1e-15)
    growth = late / ref
    exec_time = np.where(np.isfinite(stop), np.minimum(stop, t_last), t_last)
    if task == "path":
        exec_time = np.where(raw["done"], raw["end_time"], exec_time)
    out = dict(mean_error=mean, rms_error=rms, max_error=mx, final_error=final,
               execution_time=exec_time, growth=growth,
               completed=raw["done"].copy())
    if task == "path":
        s = np.clip(raw["s"], geom.start, geom.end)
        if n > 1:
            # Simpson panels chosen per member (independent of the batch)
            ds = np.empty((n - 1, B))
            panels = _simpson_panels(geom, s)
            for pn in np.unique(panels):
                sel = panels == pn
                if sel.all():
                    _arc_increments(geom, s, int(pn), ds)
                else:
                    ds[:, sel] = _arc_increments(geom, s[:, sel], int(pn))
            ds = cols(ds)
            pair_valid = True if full else valid[1:] & valid[:-1]
            seg = (0.5 * (err2[1:] + err2[:-1])) * ds
        else:
            ds = seg = np.zeros((0, B + pad))
            pair_valid = np.zeros((0, B + pad), bool)
        if pair_valid is True:
            area, covered = unpad(seg.sum(axis=0)), unpad(ds.sum(axis=0))
        else:
            area = unpad(np.where(pair_valid, seg, 0.0).sum(axis=0))
            covered = unpad(np.where(pair_valid, ds, 0.0).sum(axis=0))
        out["area"] = area
        out["area_px"] = area / PIXEL_AREA
        out["mean_distance"] = np.divide(area, covered, out=np.zeros(B),
                                         where=covered > 0)
    else:
        az = raw["azimuth"]
        out["revolutions"] = np.abs(az[idx_last, np.arange(B)]) / (2 * math.pi)
    return out


# --------------------------------------------------------------------------
# plotting (pyplot imported lazily)
# --------------------------------------------------------------------------
def plot_rcm_views(result, axes=None, *, member=None, label=None, reference=True):
    """Top (x-y) and side (x-z) views of the RCM tool tip (Figs. 2-5).

    Parameters
    ----------
    result : SimulationResult
        An RCM result.
    axes : pair of matplotlib Axes, optional
        Created (one figure, two panels) when omitted.
    member : index, optional
        The batch member to draw (required for a batch).
    label : str, optional
        Legend label of the trajectory.
    reference : bool
        Draw the reference cone's circle.

    Returns
    -------
    list of matplotlib artists
    """
    if result.task != "rcm":
        raise ValueError(f"result.task={result.task!r}: plot_rcm_views needs 'rcm'")
    r = result if member is None else result.member(member)
    if r.batch_shape:
        raise ValueError("pass member= to plot one member of a batch")
    if axes is None:
        import matplotlib.pyplot as plt

        _, axes = plt.subplots(1, 2, figsize=(9, 4.2))
    top, side = axes
    p = r.tool
    arts = []
    arts += top.plot(p[:, 0], p[:, 1], lw=0.8, label=label)
    arts += side.plot(p[:, 0], p[:, 2], lw=0.8, label=label)
    if reference:
        g = r.options["geometry"].half_angle
        a = np.linspace(0, 2 * np.pi, 361)
        arts += top.plot(np.sin(g) * np.cos(a), np.sin(g) * np.sin(a), "k--",
                         lw=0.7, label="reference cone")
        arts += side.plot([-np.sin(g), np.sin(g)], [np.cos(g)] * 2, "k--", lw=0.7)
    top.set_aspect("equal")
    top.set_xlabel("x (tool lengths)")
    top.set_ylabel("y (tool lengths)")
    top.set_title("top view")
    side.set_xlabel("x (tool lengths)")
    side.set_ylabel("z (tool lengths)")
    side.set_title("side view")
    return arts


def plot_path(result, ax=None, *, member=None, label=None, reference=True):
    """Tool trajectory over the path (x-y, mm).

    Returns
    -------
    list of matplotlib artists
    """
    if result.task != "path":
        raise ValueError(f"result.task={result.task!r}: plot_path needs 'path'")
    r = result if member is None else result.member(member)
    if r.batch_shape:
        raise ValueError("pass member= to plot one member of a batch")
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 4))
    arts = []
    if reference:
        geom = r.options["geometry"]
        s = np.linspace(geom.start, geom.end, 1000)
        x, y = geom.point(s)
        arts += ax.plot(1e3 * x, 1e3 * y, "k--", lw=0.7, label="path")
    arts += ax.plot(1e3 * r.states[:, 0], 1e3 * r.states[:, 1], lw=0.8, label=label)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal")
    return arts


# --------------------------------------------------------------------------
# the paper's runs (Tables I-II, Figs. 2-5)
# --------------------------------------------------------------------------
def paper_path_trials(k_d, *, c_taus=(0.0, 0.3, 0.6), seeds=(0, 1, 2),
                      progress=None, **kwargs):
    """The path task in cooperative mode, as in Tables I (k_d = 0) and II.

    One batch: ``c_tau`` along axis 0, seeds (trials) along axis 1, every
    other parameter the documented default (one operator model for all
    cells).

    Returns
    -------
    (SimulationResult, dict)
        The batch, and per ``c_tau`` the mean and sample standard deviation
        (``ddof=1``) over the trials of the execution time (s), the error
        area (px), and the mean distance (m): keys ``c_tau``,
        ``time_mean_s``, ``time_std_s``, ``error_mean_px``,
        ``error_std_px``, ``distance_mean_m``, ``distance_std_m``,
        ``completed``, ``diverged``.
    """
    ct = np.asarray(c_taus, dtype=float)[:, None]
    sd = np.asarray(seeds)[None, :]
    r = simulate("path", "human", k_d=k_d, c_tau=ct, seed=sd,
                 progress=progress, **kwargs)
    m = r.metrics
    dd = 1 if sd.size > 1 else 0
    table = dict(
        c_tau=ct[:, 0],
        time_mean_s=m["execution_time"].mean(axis=1),
        time_std_s=m["execution_time"].std(axis=1, ddof=dd),
        error_mean_px=m["area_px"].mean(axis=1),
        error_std_px=m["area_px"].std(axis=1, ddof=dd),
        distance_mean_m=m["mean_distance"].mean(axis=1),
        distance_std_m=m["mean_distance"].std(axis=1, ddof=dd),
        completed=m["completed"].all(axis=1),
        diverged=r.diverged.any(axis=1),
    )
    return r, table


def paper_rcm_runs(*, revolutions=5.0, initial_error=0.0, seed=0,
                   progress=None):
    """The four RCM runs of Figs. 2-5 (open/closed loop, autonomous/cooperative).

    Open loop ``k_d = 0``; closed loop the paper's ``k_d`` (0.5 autonomous,
    0.08 cooperative); every other parameter the documented default.

    Returns
    -------
    dict
        ``"fig2"`` .. ``"fig5"`` -> SimulationResult.
    """
    runs = {}
    for fig, user, kd in (("fig2", "perfect", 0.0), ("fig3", "human", 0.0),
                          ("fig4", "perfect", None), ("fig5", "human", None)):
        runs[fig] = simulate("rcm", user, k_d=kd, revolutions=revolutions,
                             initial_error=initial_error, seed=seed,
                             progress=progress)
    return runs


# --------------------------------------------------------------------------
# benchmark: the batch against a per-step scalar Python loop
# --------------------------------------------------------------------------
def _scalar_closest(geom, px, py, x1, tol):
    """Scalar twin of SinePath._solve (the monotone case, the same
    operations; falls back to the vectorised search otherwise)."""
    A, k = geom.amplitude, geom.wavenumber
    s1 = math.sin(k * x1)
    dy1 = A * s1 - py
    dx1 = x1 - px
    r1 = math.sqrt(dx1 * dx1 + dy1 * dy1)
    c1 = math.cos(k * x1)
    kr = 2.0 * k * r1
    bound = (A * k * k) * min(abs(s1) + kr, 1.0) * (
        abs(dy1) + (2.0 * A * k) * r1 * min(abs(c1) + kr, 1.0))
    if bound >= 1.0:
        out = geom._solve(np.array([px]), np.array([py]), np.array([x1]), tol)
        return tuple(float(v[0]) for v in out)
    a, b, x = px - r1, px + r1, x1
    Ak, Ak2, Ak3 = A * k, A * k * k, A * k ** 3
    small = math.sqrt(tol * geom.wavelength)
    s, c = s1, c1
    for it in range(100):
        if it:
            s, c = math.sin(k * x), math.cos(k * x)
        xe = x
        akc = Ak * c
        dy = A * s - py
        phi = (x - px) + akc * dy
        dphi = 1.0 + akc * akc - Ak2 * s * dy
        ddphi = -(Ak3 * c) * (3.0 * A * s + dy)
        if phi < 0:
            a = x
        elif phi > 0:
            b = x
        den = 2.0 * dphi * dphi - phi * ddphi
        xn = x - (2.0 * phi * dphi) / den if den != 0 else math.inf
        ok = a <= xn <= b
        conv = (ok and abs(xn - x) <= small) or (b - a <= tol)
        x = xn if ok else 0.5 * (a + b)
        if conv:
            break
    bb = k * (x - xe)
    b2 = bb * bb
    cb = 1.0 - b2 * (0.5 - b2 / 24.0)
    sb = bb * (1.0 - b2 / 6.0)
    sf, cf = s * cb + c * sb, c * cb - s * sb
    if abs(bb) > 1e-3:
        sf, cf = math.sin(k * x), math.cos(k * x)
    slope = Ak * cf
    tx = 1.0 / math.sqrt(1.0 + slope * slope)
    ty = slope * tx
    sy = A * sf
    return x, x, sy, tx, ty, (py - sy) * tx - (px - x) * ty


def _scalar_velocity(f0, f1, d0, d1, u0, u1, c, ct, kd):
    """Eq. (8) with eq. (11) for one 2-D direction, in Python floats (the
    operations of models.fixture._velocity_single)."""
    def unit(a, b):
        amax = max(abs(a), abs(b))
        if amax > 0:
            a, b = a / amax, b / amax
        else:
            a, b = 0.0, 0.0
        n = math.sqrt(a * a + b * b)
        return (a / n, b / n) if n > 0 else (0.0, 0.0)

    e0, e1 = unit(d0, d1)
    cu = e0 * u0 + e1 * u1
    k0, k1_ = u0 - e0 * cu, u1 - e1 * cu
    un = math.sqrt(u0 * u0 + u1 * u1)
    cf = e0 * f0 + e1 * f1
    fd0, fd1 = e0 * cf, e1 * cf
    fn = math.sqrt(f0 * f0 + f1 * f1)
    k1 = 1.0 - kd
    g0 = k1 * fd0 + (kd * fn) * k0
    g1 = k1 * fd1 + (kd * fn) * k1_
    zero = math.sqrt(g0 * g0 + g1 * g1) <= (2 * np.finfo(float).eps) * (
        fn * (k1 + kd * un))
    if zero:
        q0 = q1 = 0.0
    else:
        q0, q1 = unit(g0, g1)
    cf = q0 * f0 + q1 * f1
    fd0, fd1 = q0 * cf, q1 * cf
    return c * (fd0 + ct * (f0 - fd0)), c * (fd1 + ct * (f1 - fd1))


def _scalar_path_metrics(geom, time, errors, s, e0=0.0):
    """The path metrics of :func:`_metrics` for one run that neither stops
    nor reaches its end, in Python floats (record-order sums, Simpson's rule
    on each interval as :meth:`SinePath.arc_increments`)."""
    n = len(errors)
    err = [abs(e) for e in errors]
    tot = tot2 = 0.0
    for e in err:
        tot += e
        tot2 += e * e
    late = max(err[math.floor(0.75 * (n - 1)):])
    early = max(err[:max(math.ceil(0.25 * (n - 1)), 0) + 1])
    ref = max(abs(e0) if abs(e0) > 0 else early, 1e-15)
    out = dict(mean_error=tot / n, rms_error=math.sqrt(tot2 / n), max_error=max(err),
               final_error=err[-1], execution_time=time[-1], growth=late / ref)
    ak, k = geom.amplitude * geom.wavenumber, geom.wavenumber
    sc = [min(max(x, geom.start), geom.end) for x in s]
    width = max((abs(b - a) for a, b in zip(sc, sc[1:])), default=0.0)
    panels = max(1, math.ceil(width * k / 0.05))

    def speed(x):
        c = ak * math.cos(k * x)
        return math.sqrt(1.0 + c * c)

    fs = [speed(x) for x in sc]
    area = covered = 0.0
    for i in range(n - 1):
        a, b = sc[i], sc[i + 1]
        h = (b - a) / (2 * panels)
        total = fs[i] + fs[i + 1]
        for j in range(1, 2 * panels):
            total = total + (4.0 if j % 2 else 2.0) * speed(a + j * h)
        ds = abs(h / 3.0 * total)
        area += (0.5 * (err[i + 1] + err[i])) * ds
        covered += ds
    out.update(area=area, area_px=area / PIXEL_AREA,
               mean_distance=area / covered if covered > 0 else 0.0)
    return out


def _scalar_path_reference(params, human, n_ticks, seed, path=None):
    """Per-step scalar Python loop of the default cooperative path run.

    The same model as :func:`simulate` for ``task="path"``, ``user="human"``
    on the sine path with the default sensor (no noise), robot (no lag) and
    an operator that sees the display, without arm impedance - one member,
    one tick at a time, in Python floats, with the same records (every
    camera frame and the last tick) and path metrics
    (:func:`_scalar_path_metrics`).  Used by the benchmark as the baseline
    and by the tests as an independent check of the vectorised loop.

    Returns
    -------
    dict
        ``final`` (x, y) of the tool (m), ``time``, ``states`` ((x, y) per
        record), ``forces`` ((fx, fy) per record), ``errors``, ``s`` (lists
        of the records) and ``metrics`` (dict of floats).
    """
    if human.has_arm or human.sees != "display":
        raise ValueError("the scalar reference models an operator who sees the "
                         "display, without arm impedance")
    geom = SinePath() if path is None else path
    T = params["servo_period"]
    d = round(params["servo_delay"] / T)
    N = round(params["sensor_period"] / T)
    L = round(params["sensor_latency"] / params["sensor_period"])
    dh = round(params["human_delay"] / T)
    c, ct, kd, F, Kh = (params[k] for k in ("c", "c_tau", "k_d", "force",
                                            "human_gain"))
    s_err = params["error_scale"]
    tol = _TOL_FACTOR * geom.wavelength
    rng = np.random.default_rng(seed)
    sig = _HumanSignals(human, np.array([F]), 2, T, [rng], np.array([0]))
    sig.start_push(N * T)
    px = sig._px[:, 0].tolist()
    px1 = sig._px1[:, 0].tolist()
    pc2 = sig._pc2[:, 0].tolist()
    Sx, Sy = (float(v) for v in sig.trem_x0[:, 0])
    Cx, Cy = (float(v) for v in sig.trem_x1[:, 0])
    ta, tb = (v[:, 0].tolist() for v in sig.tremor_tables(N))
    tblk = []
    chunk = N * max(1, 2048 // N)
    tx0, ty0 = (float(v) for v in geom.tangent(geom.start))
    x, y = 0.0 - ty0 * params.get("initial_error", 0.0), 0.0 + tx0 * params.get(
        "initial_error", 0.0)
    cam = (geom.start, 0.0, 0.0, tx0, ty0, 0.0)
    back = (cam, cam)
    R = L + dh // N + 3
    ring = [(tx0, ty0, 0.0)] * R
    vbuf = [(0.0, 0.0)] * (d + 1)
    errs = []
    rec_t, rec_xy, rec_f, rec_s = [], [], [], []
    fx = fy = 0.0
    noise = None
    Dt = (tx0, ty0)
    u = (0.0, 0.0)
    push = F
    fbase = (0.0, 0.0)
    sq = math.sqrt(2.0 / 3.0)
    for k in range(n_ticks + 1):
        if k % chunk == 0 and k < n_ticks:
            nz = sig.noise_chunk(min(chunk, n_ticks - k))
            noise = None if nz is None else nz[:, :, 0].T.tolist()
            k0 = k
        frame = k % N == 0
        if frame:
            j = k // N
            c2 = back[0]  # the closest point two frames back (as _guess)
            g = c2[0] + ((x - c2[1]) * c2[3] + (y - c2[2]) * c2[4]) * c2[3]
            cam = _scalar_closest(geom, x, y, g, tol)
            back = (back[1], cam)
            ring[j % R] = (cam[3], cam[4], cam[5])
            errs.append(cam[5])
            rec_t.append(k * T)
            rec_xy.append((x, y))
            rec_s.append(cam[0])
            jf = j - L
            tx, ty, ef = ring[jf % R] if jf >= 0 else (tx0, ty0, 0.0)
            Dt = (tx, ty)
            u = ((s_err * ef) * ty, -(s_err * ef) * tx)
            if human.push_variation:
                ssum = (px[0] + px[1]) + px[2]
                px, px1 = px1, [c * b - a for c, b, a in zip(pc2, px1, px)]
                push = F * max(1.0 + (human.push_variation * sq) * ssum, 0.0)
            if human.tremor and k < n_ticks:  # this frame's tremor block
                nb = min(N, n_ticks - k)
                tblk = [(ta[i] * Cx - tb[i] * Sx, ta[i] * Cy - tb[i] * Sy)
                        for i in range(nb)]
                Sx, Cx = ta[nb] * Cx - tb[nb] * Sx, ta[nb + 1] * Cx - tb[nb + 1] * Sx
                Sy, Cy = ta[nb] * Cy - tb[nb] * Sy, ta[nb + 1] * Cy - tb[nb + 1] * Sy
                kf = k
        if k == n_ticks:
            if frame:  # this record's force: the last tick's
                rec_f.append((fx, fy))
            break
        if frame or (k - dh) % N == 0:
            jh = (k - dh) // N - L
            eh = ring[jh % R][2] if (k >= dh and jh >= 0) else 0.0
            fbase = (push * Dt[0] + (Kh * eh) * Dt[1],
                     push * Dt[1] + -(Kh * eh) * Dt[0])
        fx, fy = fbase
        if human.tremor:
            fx, fy = fx + tblk[k - kf][0], fy + tblk[k - kf][1]
        if noise is not None:
            fx, fy = fx + noise[0][k - k0], fy + noise[1][k - k0]
        if frame:
            rec_f.append((fx, fy))
        v = _scalar_velocity(fx, fy, Dt[0], Dt[1], u[0], u[1], c, ct, kd)
        if d:
            vbuf[k % (d + 1)] = v
            va = vbuf[(k + 1) % (d + 1)]
        else:
            va = v
        x += T * va[0]
        y += T * va[1]
    if n_ticks % N:  # the run ends between frames: the last record (with
        # the error of the last frame, as simulate)
        rec_t.append(n_ticks * T)
        rec_xy.append((x, y))
        rec_s.append(cam[0])
        errs.append(cam[5])
        rec_f.append((fx, fy))
    metrics = _scalar_path_metrics(geom, rec_t, errs, rec_s,
                                   params.get("initial_error", 0.0))
    return dict(final=(x, y), time=rec_t, states=rec_xy, forces=rec_f,
                errors=errs, s=rec_s, metrics=metrics)


# --------------------------------------------------------------------------
# a batch split over worker processes (the benchmark's 2-core configuration)
# --------------------------------------------------------------------------
def _simulate_chunk(task, user, kwargs):
    """Worker: one :func:`simulate` call (module level, so it pickles).  The
    path task's ``tool`` (the states with a zero z) is left out of the
    transfer and rebuilt by :func:`_merge_batches`."""
    r = simulate(task, user, **kwargs)
    if task == "path":
        from dataclasses import replace

        r = replace(r, tool=None)
    return r


def _warm_worker():
    """Worker initializer: imports and a tiny run, before any timing."""
    simulate("path", "human", duration=0.1, seed=[0, 1], progress=False)


def _merge_batches(parts):
    """Concatenate results of consecutive 1-D batch chunks along the batch
    axis into the result of the whole batch (bitwise: the members of a batch
    are independent, see ``simulate``)."""
    first = parts[0]
    for r in parts[1:]:
        if len(r.batch_shape) != 1 or r.options["n_ticks"] != first.options["n_ticks"] \
                or not np.array_equal(r.time, first.time):
            raise RuntimeError("batch chunks ran different tick counts; they "
                               "cannot be merged")

    def cat(get, axis):
        return np.concatenate([get(r) for r in parts], axis=axis)

    params = {k: (cat(lambda r: r.params[k], 0) if np.ndim(v) else v)
              for k, v in first.params.items()}
    states = cat(lambda r: r.states, 1)
    if first.tool is None:  # the path task's, as _run_path builds it
        tool = np.concatenate([states, np.zeros(states.shape[:-1] + (1,))],
                              axis=-1)
    else:
        tool = cat(lambda r: r.tool, 1)
    return SimulationResult(
        task=first.task, user=first.user, time=first.time,
        states=states, tool=tool,
        forces=cat(lambda r: r.forces, 1), errors=cat(lambda r: r.errors, 1),
        metrics={k: cat(lambda r: r.metrics[k], 0) for k in first.metrics},
        diverged=cat(lambda r: r.diverged, 0),
        divergence_time=cat(lambda r: r.divergence_time, 0),
        error_unit=first.error_unit, params=params, options=first.options,
        along=cat(lambda r: r.along, 1))


def _simulate_split(executor, workers, task, user, seed, **kwargs):
    """:func:`simulate` of a 1-D batch of seeds, split into ``workers``
    consecutive chunks run on ``executor``, merged into one result."""
    seed = np.asarray(seed)
    bounds = np.linspace(0, seed.size, workers + 1).round().astype(int)
    futures = [executor.submit(_simulate_chunk, task, user,
                               dict(kwargs, seed=seed[a:b]))
               for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    return _merge_batches([f.result() for f in futures])


def benchmark_simulation(n_batch=1000, *, n_baseline=4, duration=12.0, seed=0,
                         k_d=None, c_tau=None, human=None, repeat=7,
                         workers=None):
    """Robot steps per second: a batch of path runs against a scalar loop.

    Runs ``n_batch`` cooperative path-task simulations (the documented
    defaults: sine path, :class:`HumanModel` operator seeing the 30 Hz
    display, with tremor and push variation; seeds ``seed .. seed + n_batch
    - 1``) in one vectorised batch in this process, the same batch split
    into ``workers`` consecutive chunks run by as many worker processes
    (:class:`concurrent.futures.ProcessPoolExecutor`, started and warmed up
    before any timing; the chunks' results are merged into the result of
    the whole batch, and checked to equal the single-process one bitwise),
    and the first ``n_baseline`` of the same runs through
    :func:`_scalar_path_reference` - a per-step scalar Python loop of the
    same model in Python floats, with the same records and path metrics -
    side by side in this process, checking that it gives the same final
    tool positions and metrics.  Each measurement is the
    best of ``repeat`` (wall clock), the configurations alternating so that
    they see the same machine load; the single process and the scalar loop
    are also timed in process CPU time, which other processes' load does
    not inflate.

    Parameters
    ----------
    n_batch : int
        Batch size (>= 1).
    n_baseline : int
        Runs of the scalar loop (>= 1; it is slow).
    duration : float
        Simulated time per run (s); the path is long enough that no run
        reaches its end.
    seed : int
        First seed.
    k_d, c_tau : float, optional
        Gains (default ``paper_design("path", "human")``).
    human : HumanModel, optional
        Operator extras (default ``HumanModel()``).
    repeat : int
        Repetitions of each measurement (the best counts; default 7: the
        batch runs about five times longer than the baseline, and on a
        shared machine a longer run needs more tries to be undisturbed).
    workers : int, optional
        Processes of the split configuration (default ``min(2, CPUs)``;
        1 measures the single process only).

    Returns
    -------
    dict
        ``sim_steps_per_s`` (batch robot steps per wall-clock second of the
        faster configuration, named by ``sim_config``: ``"1 process"`` or
        ``"<w> processes"``), ``sim_steps_per_s_1proc`` and (``workers > 1``)
        ``sim_steps_per_s_<w>proc``, ``sim_baseline_steps_per_s`` (the
        scalar loop's), ``sim_speedup`` (best configuration over the scalar
        loop) and ``sim_speedup_1proc``; in CPU time
        ``sim_cpu_steps_per_s_1proc``, ``sim_baseline_cpu_steps_per_s`` and
        ``sim_cpu_speedup_1proc``; ``n_batch``, ``n_baseline``, ``n_ticks``,
        ``workers``, ``batch_seconds`` (best configuration),
        ``batch_seconds_1proc``, ``batch_seconds_<w>proc``,
        ``baseline_seconds``, ``max_position_difference_m`` (batch against
        scalar loop, final positions; 0 when they agree bitwise),
        ``split_bitwise_equal`` (the merged result of the worker processes
        equals the single-process result in every array and metric) and
        ``load_average_start``, ``load_average`` (the machine's 1-minute
        load before and after the measurements, for context).
    """
    import os

    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    for name, v, lo in (("n_batch", n_batch, 1), ("n_baseline", n_baseline, 1),
                        ("repeat", repeat, 1), ("workers", workers, 1)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
            raise ValueError(f"{name}={v!r} must be an integer >= {lo}")
    workers = int(min(workers, n_batch))
    duration = _scalar_time(duration, "duration", positive=True)
    if human is None:
        human = HumanModel()
    p = paper_design("path", "human")
    if k_d is not None:
        p["k_d"] = float(k_d)
    if c_tau is not None:
        p["c_tau"] = float(c_tau)
    load_start = float(os.getloadavg()[0])
    seeds = np.arange(seed, seed + n_batch)
    # long enough a path that no run reaches its end inside `duration`
    geom = SinePath(end=SinePath().wavelength * 100)
    kw = {k: p[k] for k in CANONICAL_KEYWORDS}
    kw.update(duration=duration, path=geom, human=human, progress=False)
    simulate("path", "human", seed=seed, **dict(kw, duration=10 * p["servo_period"]))
    n_ticks = int(math.ceil(duration / p["servo_period"] - 1e-9))
    nb = min(n_baseline, n_batch)
    pool = None
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(workers, initializer=_warm_worker)
    try:
        if pool is not None:  # start and warm every worker before timing
            for f in [pool.submit(_time.sleep, 0.2) for _ in range(workers)]:
                f.result()
            _simulate_split(pool, workers, "path", "human", seeds, **kw)
        t_one = t_split = t_base = c_one = c_base = math.inf
        for _ in range(repeat):  # interleaved, so that all see the same load
            t0, c0 = _time.perf_counter(), _time.process_time()
            r = simulate("path", "human", seed=seeds, **kw)
            t_one = min(t_one, _time.perf_counter() - t0)
            c_one = min(c_one, _time.process_time() - c0)
            if pool is not None:
                t0 = _time.perf_counter()
                rs = _simulate_split(pool, workers, "path", "human", seeds, **kw)
                t_split = min(t_split, _time.perf_counter() - t0)
            t0, c0 = _time.perf_counter(), _time.process_time()
            ref = [_scalar_path_reference(p, human, n_ticks, int(s), path=geom)
                   for s in seeds[:nb]]
            t_base = min(t_base, _time.perf_counter() - t0)
            c_base = min(c_base, _time.process_time() - c0)
    finally:
        if pool is not None:
            pool.shutdown()
    if int(r.options["n_ticks"]) != n_ticks:
        raise RuntimeError("batch and scalar loop ran different tick counts")
    final = r.states[-1]
    diff = max(max(abs(final[i, 0] - ref[i]["final"][0]),
                   abs(final[i, 1] - ref[i]["final"][1])) for i in range(nb))
    # the scalar runs' metrics against the batch's (the same formulas in
    # Python floats; numpy's and libm's cos may differ in the last bit)
    mdiff = max(abs(ref[i]["metrics"][key] - float(r.metrics[key][i]))
                / max(abs(float(r.metrics[key][i])), 1e-300)
                for i in range(nb) for key in ref[i]["metrics"])
    steps = n_batch * n_ticks
    base_rate = nb * n_ticks / t_base
    out = dict(sim_steps_per_s_1proc=steps / t_one,
               sim_baseline_steps_per_s=base_rate,
               sim_speedup_1proc=steps / t_one / base_rate,
               sim_cpu_steps_per_s_1proc=steps / c_one,
               sim_baseline_cpu_steps_per_s=nb * n_ticks / c_base,
               sim_cpu_speedup_1proc=(steps / c_one) / (nb * n_ticks / c_base),
               n_batch=int(n_batch), n_baseline=int(nb), n_ticks=n_ticks,
               workers=workers, batch_seconds_1proc=t_one,
               baseline_seconds=t_base,
               max_position_difference_m=float(diff),
               max_metric_rel_difference=float(mdiff))
    best, config = t_one, "1 process"
    if pool is not None:
        out[f"sim_steps_per_s_{workers}proc"] = steps / t_split
        out[f"batch_seconds_{workers}proc"] = t_split
        out["split_bitwise_equal"] = _results_equal(rs, r)
        if t_split < best:
            best, config = t_split, f"{workers} processes"
    out.update(sim_steps_per_s=steps / best, sim_config=config,
               sim_speedup=steps / best / base_rate, batch_seconds=best,
               load_average_start=load_start,
               load_average=float(os.getloadavg()[0]))
    return out


def _results_equal(a, b):
    """True when two results hold bitwise equal arrays and metrics."""
    arrays = ("time", "states", "tool", "forces", "errors", "diverged",
              "divergence_time", "along")
    return (all(np.array_equal(getattr(a, k), getattr(b, k)) for k in arrays)
            and a.metrics.keys() == b.metrics.keys()
            and all(np.array_equal(a.metrics[k], b.metrics[k]) for k in a.metrics)
            and a.options["n_ticks"] == b.options["n_ticks"])
