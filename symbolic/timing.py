"""Timing structure of the canonical fixture loop: whole ticks and frames.

The timing keywords of :func:`symbolic.closed_loop` (``servo_period``,
``servo_delay``, ``sensor_period``, ``sensor_latency``, ``human_delay``) fix
the *structure* of the linear model: the number of shift-register states and
the lifting factor.  This module validates them and converts them to the
integer counts

``d``
    servo delay in ticks, ``servo_delay / servo_period``;
``N``
    ticks per sensor frame, ``sensor_period / servo_period``;
``L``
    sensor latency in frames, ``sensor_latency / sensor_period``;
``d_h``
    human visuomotor delay in ticks, ``human_delay / servo_period``.

Whole multiples are checked with a relative tolerance of 1e-9, at most
1e-6 tick (frame; :data:`models._checks.WHOLE_ATOL_MAX`), plus the rounding
error of the division (``(1/30) / (1/300)`` is ``10.000000000000002`` in
floating point).

Size limit
----------
The number of states ``n`` of the model and the ticks per frame ``N`` are at
most :data:`MAX_LOOP_ORDER` (600).  The bound is physical: a human's
visuomotor delay is 0.1-0.3 s (the paper's model: 0.15 s), a cooperative
robot's servo runs at 100 Hz-1 kHz (the paper's: 300 Hz) and a camera's
latency is a few frames, so 0.5 s of delay at 1 kHz (500 ticks) plus 0.1 s
of camera latency is beyond every real design.  It is also a bound on work:
each analysis point computes the eigenvalues of an ``n x n`` matrix
(``O(n^3)``), and :func:`analysis.stable_kd_intervals` on the path with the
human at a 1 ms servo measured 8 s / 134 MB at 302 states, 7.7 s / 213 MB at
602 and 224 s / 411 MB at 1002 (2 cores, load 6).  A 10 s delay at 300 Hz
(3000 ticks) or ``human_delay = 1e6`` is refused with a message naming the
keyword, instead of allocating gigabytes to petabytes.

State layout
------------
The state of the (lifted) model, at a tick (``N = 1``) or at the start of a
sensor frame (``N > 1``), is ordered as

``e``
    true error (m for the path, rad for the cone);
``v[k-1] .. v[k-d]``
    normal velocity commands waiting in the servo delay line (m/s or rad/s);
``e[k-1] .. e[k-m]``
    past true errors, the human's delay line (and the sensor's, when the
    held sample is one of them), ``m = max(d_h, L N)`` when ``N = 1`` or
    ``L N <= d_h``, else ``m = d_h``;
``e[(j-1)N] .. e[(j-L)N]``
    past frame samples, only when ``N > 1`` and ``L N > d_h`` (a separate
    frame-rate register of length ``L``).

Sharing the delay line between the human and the sensor keeps the
realisation free of duplicated states (a duplicate would add a nilpotent
block, i.e. spurious poles at ``z = 0`` that eigenvalue solvers scatter).
"""

from __future__ import annotations

from dataclasses import dataclass

from models._checks import MAX_DELAY_TICKS, WHOLE_RTOL, check_time, whole_multiple

__all__ = ["Structure", "structure_of", "WHOLE_RTOL", "MAX_LOOP_ORDER"]

#: Largest number of states of the linear loop model, and of servo ticks per
#: sensor frame (see "Size limit" in the module docstring).
MAX_LOOP_ORDER = MAX_DELAY_TICKS


@dataclass(frozen=True)
class Structure:
    """Integer timing structure and state layout of the linear loop.

    Attributes
    ----------
    servo_delay_ticks : int
        ``d``, servo delay (ticks).
    sensor_ticks : int
        ``N``, servo ticks per sensor frame.
    latency_frames : int
        ``L``, sensor latency (frames).
    human_delay_ticks : int
        ``d_h``, human visuomotor delay (ticks).
    arm : bool
        The operator's passive arm impedance is on: its backward
        differences need ``e[k-1]`` and ``e[k-2]``, so the error line has at
        least two states.
    """

    servo_delay_ticks: int
    sensor_ticks: int
    latency_frames: int
    human_delay_ticks: int
    arm: bool = False

    @property
    def merged(self):
        """True when the held sample is read from the error delay line."""
        N, L = self.sensor_ticks, self.latency_frames
        return N == 1 or L * N <= self.human_delay_ticks

    @property
    def error_line(self):
        """Length ``m`` of the delay line of past true errors (ticks)."""
        N, L, dh = self.sensor_ticks, self.latency_frames, self.human_delay_ticks
        m = max(dh, L * N) if self.merged else dh
        return max(m, 2) if self.arm else m

    @property
    def frame_line(self):
        """Length of the separate frame-sample register (frames)."""
        return 0 if self.merged else self.latency_frames

    @property
    def n_tick(self):
        """Number of tick-level states ``1 + d + m``."""
        return 1 + self.servo_delay_ticks + self.error_line

    @property
    def n_states(self):
        """Number of states of the (lifted) model."""
        return self.n_tick + self.frame_line

    @property
    def sensor_index(self):
        """Index of the state the held measurement reads (``e[(j-L)N]``)."""
        d, N, L = self.servo_delay_ticks, self.sensor_ticks, self.latency_frames
        if L == 0:
            return 0
        if self.merged:
            return d + L * N
        return self.n_tick + L - 1

    @property
    def human_index(self):
        """Index of the state the human reacts to (``e[k-d_h]``)."""
        dh = self.human_delay_ticks
        return 0 if dh == 0 else self.servo_delay_ticks + dh

    def state_names(self):
        """State names in layout order (tuple of str)."""
        d = self.servo_delay_ticks
        names = ["e"]
        names += [f"v[k-{i}]" for i in range(1, d + 1)]
        names += [f"e[k-{i}]" for i in range(1, self.error_line + 1)]
        names += [f"e[(j-{i})N]" for i in range(1, self.frame_line + 1)]
        return tuple(names)

    def as_dict(self):
        """The four integer counts as a dict."""
        return dict(
            servo_delay_ticks=self.servo_delay_ticks,
            sensor_ticks=self.sensor_ticks,
            latency_frames=self.latency_frames,
            human_delay_ticks=self.human_delay_ticks,
        )


def _scalar_time(value, name, *, positive):
    """Validate a scalar time in seconds; return it as float."""
    return check_time(value, name, positive=positive)


def _whole(ratio, name, value, unit_name, unit):
    """``value / unit`` as a whole count (:func:`models._checks.whole_multiple`)."""
    return whole_multiple(value, unit, name=name, unit_name=unit_name)


def structure_of(*, servo_period, servo_delay=0.0, sensor_period=None,
                 sensor_latency=0.0, human_delay=0.0, arm=False):
    """Validated integer timing structure of the canonical loop.

    Parameters
    ----------
    servo_period : float
        Servo period ``T`` (s), > 0.
    servo_delay : float, optional
        Servo delay (s), a whole number ``d >= 0`` of ticks.
    sensor_period : float, optional
        Sensor frame period (s), a whole number ``N >= 1`` of ticks;
        default ``servo_period``.
    sensor_latency : float, optional
        Sensor latency (s), a whole number ``L >= 0`` of frames.
    human_delay : float, optional
        Human visuomotor delay (s), a whole number ``d_h >= 0`` of ticks.
    arm : bool, optional
        The operator's arm impedance is modelled (``Structure.arm``).

    Returns
    -------
    Structure
        The counts ``d, N, L, d_h`` and the state layout.

    Raises
    ------
    ValueError
        For non-scalar, non-finite, negative (or non-positive periods) or
        non-whole values; the message names the argument.

    Examples
    --------
    >>> st = structure_of(servo_period=1/300, servo_delay=1/300,
    ...                   sensor_period=1/30, sensor_latency=1/30)
    >>> st.as_dict()
    {'servo_delay_ticks': 1, 'sensor_ticks': 10, 'latency_frames': 1, 'human_delay_ticks': 0}
    >>> st.state_names()
    ('e', 'v[k-1]', 'e[(j-1)N]')
    """
    T = _scalar_time(servo_period, "servo_period", positive=True)
    sd = _scalar_time(servo_delay, "servo_delay", positive=False)
    if sensor_period is None:
        Ts = T
    else:
        Ts = _scalar_time(sensor_period, "sensor_period", positive=True)
    lat = _scalar_time(sensor_latency, "sensor_latency", positive=False)
    hd = _scalar_time(human_delay, "human_delay", positive=False)
    d = _whole(sd / T, "servo_delay", sd, "servo_period", T)
    N = _whole(Ts / T, "sensor_period", Ts, "servo_period", T)
    if N < 1:
        raise ValueError(
            f"sensor_period={Ts:g} s is shorter than servo_period={T:g} s "
            f"(allowed: 1, 2, ... times servo_period)"
        )
    L = _whole(lat / Ts, "sensor_latency", lat, "sensor_period", Ts)
    dh = _whole(hd / T, "human_delay", hd, "servo_period", T)
    st = Structure(d, N, L, dh, bool(arm))
    if st.n_states > MAX_LOOP_ORDER or N > MAX_LOOP_ORDER:
        _too_large(st, T, sd, Ts, lat, hd)
    return st


def _too_large(st, T, sd, Ts, lat, hd):
    """Raise the ValueError of the size limit, naming the largest count."""
    d, N, L, dh = (st.servo_delay_ticks, st.sensor_ticks, st.latency_frames,
                   st.human_delay_ticks)
    ticks = {"human_delay": (dh, hd), "sensor_latency": (L * N, lat),
             "servo_delay": (d, sd), "sensor_period": (N, Ts)}
    name = max(ticks, key=lambda k: ticks[k][0])
    count, value = ticks[name]
    raise ValueError(
        f"{name}={value:g} s is {count} ticks of servo_period={T:g} s: the loop "
        f"model would have {st.n_states} states and {N} ticks per sensor frame "
        f"(allowed: at most {MAX_LOOP_ORDER} of each, symbolic.timing."
        f"MAX_LOOP_ORDER: 0.5 s of delay at a 1 kHz servo; longer delays or "
        f"finer servo periods are outside the model's physical range)"
    )
