"""Documented default parameters of the paper's two tasks.

One definition, shared by the simulator (:mod:`models.simulate`), the
symbolic plants (:mod:`symbolic.plants`), the analysis and every command line.
All values are SI (s, m, N, rad).  The paper gives the gains ``k_d`` (0.5
autonomous, 0.08 cooperative), the camera rate (30 Hz), the image size and
pixel scale, and the path geometry; everything else below is an assumption,
stated with its reasoning, since the paper does not report it.

Default ``k_d`` per design (:data:`DEFAULT_KD`)
-----------------------------------------------
The paper ran the cone autonomously with ``k_d = 0.5`` and both tasks
cooperatively with 0.08 (section IV.B): these are the defaults of those three
designs.  It never ran the sine path autonomously, and its 0.5 is unstable
there (spectral radius 1.97 at the defaults below; the stable set is
``0 < k_d < 0.1917``).  The autonomous path's default is the analysis's
recommendation instead: :func:`analysis.recommend_kd` ``("path", "perfect",
min_delay_margin_s=0.05)`` with the requirements of ``designs/paper.toml``
(gain margin 2, phase margin 45 deg, delay margin 50 ms) over its default
force range 1-4 N (half to twice the nominal 2 N) returns
``k_d = 0.05567`` (phase margin binding at 4 N), rounded down to
``k_d = 0.055``.  At 4 N it has gain margin 2.04, phase margin 45.6 deg and
delay margin 54.6 ms; at the nominal 2 N gain margin 4.08 (the Jury bound
``T a < sqrt(26) - 5`` of the frame polynomial ``z^3 - z^2 + 9 T a z + T a``),
phase margin 67.7 deg and spectral radius 0.552 per frame.

Keywords (the canonical model of :func:`symbolic.closed_loop`)
-------------------------------------------------------------
``c``
    Admittance gain (m/(N s) for the path, rad/(N m s) for the cone).
``c_tau``
    Non-preferred compliance ratio in [0, 1].
``k_d``
    Closed-loop gain of eq. (11), in [0, 1).
``force``
    Nominal user force along the preferred direction (N for the path; the
    torque magnitude about the cone axis, N m, for the RCM task).
``servo_period``
    Robot servo period ``T`` (s).
``servo_delay``
    Delay from force/error to applied velocity (s, whole ticks).
``sensor_period``, ``sensor_latency``
    Error sampling period (s, whole ticks) and latency (s, whole frames).
``human_gain``, ``human_delay``
    Operator corrective gain (N/m, or N m/rad) and visuomotor delay (s).
``error_scale``
    Unit of the measured error per metre (or per radian).
"""

from __future__ import annotations

import math

__all__ = [
    "SERVO_PERIOD",
    "CAMERA_PERIOD",
    "PIXEL_AREA",
    "PIXEL_PITCH",
    "PIXELS_PER_METRE",
    "PAPER_KD",
    "DEFAULT_KD",
    "TASKS",
    "USERS",
    "paper_design",
]

#: Robot servo period T (s).  The Steady Hand servo rate is not given in the
#: paper; 300 Hz lies in the 1-10 ms range typical of admittance-controlled
#: cooperative robots of that generation and makes the 30 Hz camera frame a
#: whole number (10) of servo ticks.
SERVO_PERIOD = 1.0 / 300.0

#: Camera frame period (s): the XVision tracker ran at 30 Hz (section V).
CAMERA_PERIOD = 1.0 / 30.0

#: Area of one pixel (m^2): "640x480 pixel images where 1 pixel equals
#: 0.002 mm^2" (section V).
PIXEL_AREA = 0.002e-6

#: Side of one (square) pixel on the path plane (m): sqrt(0.002 mm^2)
#: = 0.0447 mm.
PIXEL_PITCH = math.sqrt(PIXEL_AREA)

#: Error scale of the path fixture when the error is measured in pixels
#: (px/m), 22 360.7 px/m.  The paper measures the path error in camera pixels.
PIXELS_PER_METRE = 1.0 / PIXEL_PITCH

#: The paper's closed-loop gains (section IV.B): trial and error.  The
#: paper's 0.5 (autonomous) is the cone's; on the path it is unstable (see
#: :data:`DEFAULT_KD`).
PAPER_KD = {"perfect": 0.5, "human": 0.08}

#: Default ``k_d`` of each ``(task, user)`` design: the paper's gains where
#: the paper ran the design (cone autonomous 0.5; both tasks cooperative
#: 0.08); for the autonomous path, which the paper never ran (its 0.5 is
#: unstable there: spectral radius 1.97), :func:`analysis.recommend_kd`'s
#: design for gain margin 2, phase margin 45 deg and delay margin 50 ms over
#: 1-4 N (0.05567), rounded down (module docstring).
DEFAULT_KD = {
    ("rcm", "perfect"): PAPER_KD["perfect"],
    ("rcm", "human"): PAPER_KD["human"],
    ("path", "perfect"): 0.055,
    ("path", "human"): PAPER_KD["human"],
}

#: Keywords of the operator's passive arm impedance in the linear model
#: (:func:`symbolic.plant_arrays`; off unless given, human user only).  The
#: simulator's are :class:`models.users.HumanModel` fields of the same names.
ARM_KEYWORDS = ("arm_mass", "arm_damping", "arm_stiffness", "lever_arm")

#: Keywords of the admittance controller's own dynamics (issue 13; off unless
#: given): force filter cut-off (Hz, None = off), rendered mass (kg, kg m^2
#: on the cone, 0 = off), velocity-loop bandwidth (Hz, None = ideal).  The
#: same keywords in :func:`symbolic.plant_arrays` and
#: :func:`models.simulate.simulate` (:mod:`symbolic.controller`,
#: :mod:`models.controller`).
CONTROLLER_KEYWORDS = ("force_filter_hz", "virtual_mass",
                       "velocity_bandwidth_hz")

TASKS = ("rcm", "path")
USERS = ("perfect", "human")

# Per-task defaults.  See the module docstring for units.
_TASK_DEFAULTS = {
    # RCM cone (section IV).  A perfect user applies 0.2 N m about the cone
    # axis; with c = 5 rad/(N m s) the tool sweeps the cone at 1 rad/s
    # (a revolution in 6.3 s).  Encoders are read every tick; the velocity
    # command reaches the joints one tick later.  The error is the cone-angle
    # deviation in radians (error_scale 1).
    "rcm": dict(
        c=5.0,
        force=0.2,
        servo_period=SERVO_PERIOD,
        servo_delay=SERVO_PERIOD,
        sensor_period=SERVO_PERIOD,
        sensor_latency=0.0,
        error_scale=1.0,
    ),
    # Sine path (section V).  2 N of push with c = 4 mm/(N s) gives 8 mm/s
    # along the path.  The camera samples the error at 30 Hz and the tracker
    # result is one frame old when it is used (latency 1 frame); the error is
    # measured in pixels.
    "path": dict(
        c=0.004,
        force=2.0,
        servo_period=SERVO_PERIOD,
        servo_delay=SERVO_PERIOD,
        sensor_period=CAMERA_PERIOD,
        sensor_latency=CAMERA_PERIOD,
        error_scale=PIXELS_PER_METRE,
    ),
}

# Per-user defaults.  The autonomous mode of the paper ("perfect" user) has no
# corrective force.  The operator model: visuomotor delay 0.15 s (the
# 0.1-0.25 s range of visually guided corrections), and a corrective gain
# chosen so that with c_tau = 0.3 the operator alone closes the error with a
# time constant of a few seconds (an assumption; the paper does not measure
# it).
_USER_DEFAULTS = {
    ("rcm", "perfect"): dict(c_tau=0.0, human_gain=0.0, human_delay=0.0),
    ("rcm", "human"): dict(c_tau=0.3, human_gain=0.2, human_delay=0.15),
    ("path", "perfect"): dict(c_tau=0.3, human_gain=0.0, human_delay=0.0),
    ("path", "human"): dict(c_tau=0.3, human_gain=300.0, human_delay=0.15),
}


def paper_design(task, user, *, k_d=None):
    """Canonical keywords of the paper's design for ``task`` and ``user``.

    Parameters
    ----------
    task : {"rcm", "path"} or models.fixtures.Fixture
        RCM cone (section IV) or vision-guided sine path (section V); a
        fixture (or a built-in fixture name, ``"module:attribute"``) takes
        the design of its family: the cone's for an orientation fixture,
        the path's otherwise (:func:`models.fixtures.registry.task_family`).
    user : {"perfect", "human"}
        Autonomous mode or cooperative mode with the operator model.
    k_d : float, optional
        Closed-loop gain; default :data:`DEFAULT_KD` ``[(task, user)]``: the
        paper's where the paper ran the design (cone autonomous 0.5, both
        tasks cooperative 0.08), and 0.055 for the autonomous path, which the
        paper did not run (its 0.5 is unstable there; module docstring).

    Returns
    -------
    dict
        The keywords of :func:`symbolic.closed_loop`, ``k_d`` included.

    Examples
    --------
    >>> d = paper_design("path", "human")
    >>> d["k_d"], d["sensor_period"] == CAMERA_PERIOD
    (0.08, True)
    >>> paper_design("path", "perfect")["k_d"], paper_design("rcm", "perfect")["k_d"]
    (0.055, 0.5)
    """
    if not (isinstance(task, str) and task in TASKS):
        # a fixture (or its name): the defaults of its family, the cone's
        # for rotation (rad, N m), the path's for translation (m, N)
        from .fixtures.registry import task_family

        task = task_family(task)
    if user not in USERS:
        raise ValueError(f"user={user!r} is not one of {USERS}")
    d = dict(_TASK_DEFAULTS[task])
    d.update(_USER_DEFAULTS[(task, user)])
    d["k_d"] = DEFAULT_KD[(task, user)] if k_d is None else float(k_d)
    return d
