"""The validation grid: a case is a task, a user and keywords off the defaults.

:class:`ValidationCase` and :func:`validation_cases` (the 223 cases of
``paper_figs/validation.csv`` and the 10 of the tests).  The validation they
feed is described in :mod:`analysis.validate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from models.params import CONTROLLER_KEYWORDS, TASKS, USERS, paper_design

from ..stability import DESIGN_KEYWORDS

__all__ = ["ValidationCase", "validation_cases"]


#: Keywords of a case (the design keywords without ``k_d``).
_CASE_KEYWORDS = tuple(k for k in DESIGN_KEYWORDS if k != "k_d")


#: Keywords that are batch arrays in the simulator (the others fix the
#: structure of a simulate call).
_BATCH_KEYWORDS = ("c", "c_tau", "force", "human_gain")


@dataclass(frozen=True)
class ValidationCase:
    """One parameter case: a task, a user and keywords off the defaults.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    params : tuple of (str, float)
        Keywords of :func:`symbolic.closed_loop` (SI units, ``k_d``
        excluded) that differ from :func:`models.params.paper_design`.
    label : str
        Short description (``"servo_delay=3T"``).

    Examples
    --------
    >>> case = ValidationCase.make("path", "perfect", force=4.0)
    >>> case.design()["force"], case.design()["sensor_latency"] == 1 / 30
    (4.0, True)
    """

    task: str
    user: str
    params: tuple = ()
    label: str = ""

    def __post_init__(self):
        if self.task not in TASKS:
            raise ValueError(f"task={self.task!r} is not one of {TASKS}")
        if self.user not in USERS:
            raise ValueError(f"user={self.user!r} is not one of {USERS}")
        params = tuple(sorted((str(k), float(v)) for k, v in dict(self.params).items()
                              if v is not None))
        for key, _ in params:
            if key not in _CASE_KEYWORDS + CONTROLLER_KEYWORDS:
                raise TypeError(
                    f"ValidationCase got an unexpected keyword argument {key!r} "
                    f"(allowed: {', '.join(_CASE_KEYWORDS)}; k_d is searched)")
        object.__setattr__(self, "params", params)
        if not self.label:
            object.__setattr__(self, "label", ", ".join(
                f"{k}={v:g}" for k, v in params) or "defaults")

    @classmethod
    def make(cls, task, user, *, label="", **params):
        """A case from keywords (``force=4.0``, ``servo_delay=3 / 300``)."""
        return cls(task, user, tuple(params.items()), label)

    def design(self):
        """All keywords of the model except ``k_d`` (defaults filled in)."""
        d = paper_design(self.task, self.user)
        d.pop("k_d")
        d.update(dict(self.params))
        return d

    def structure(self):
        """The keywords that are scalars in one simulate call."""
        d = self.design()
        return tuple((k, d[k]) for k in _CASE_KEYWORDS + CONTROLLER_KEYWORDS
                     if k not in _BATCH_KEYWORDS and k in d)


def validation_cases(grid="full"):
    """The validation grid: cases of both tasks and both users.

    Parameters
    ----------
    grid : {"full", "coarse"}
        ``"coarse"``: 10 cases (the four defaults and one or two variations
        each, for the tests).  ``"full"``: variations of force, ``c_tau``,
        servo delay, servo period, camera latency, human gain and delay, and
        the error unit around the defaults (220 cases), and three cases the
        validation must exclude (``c_tau = 1``; two stable pieces).

    Returns
    -------
    tuple of ValidationCase

    Notes
    -----
    The cone's default boundary is ``k_d = 300/301 = 0.9967`` (one tick of
    servo delay, ``T a < 1``); there a relative disagreement in ``k_d`` is a
    weak test (``dk_d / k_d = (1 - k_d) dg / g``).  The grid therefore also
    measures the cone's error in degrees (``error_scale = 180/pi``), with
    more servo delay (3 and 10 ticks), a slower servo (100 Hz) and larger
    torques, which bring the boundary down to ``k_d`` = 0.07-0.84; the result
    reports the disagreement in the loop gain ``g`` as well.

    Examples
    --------
    >>> len(validation_cases("coarse")), len(validation_cases("full"))
    (10, 223)
    """
    T = 1.0 / 300.0
    deg = 180.0 / math.pi
    mk = ValidationCase.make
    if grid == "coarse":
        return (
            mk("path", "perfect"),
            mk("path", "perfect", force=4.0),
            mk("path", "perfect", sensor_latency=0.0, c_tau=0.0),
            mk("path", "human"),
            mk("path", "human", human_gain=1000.0, c_tau=0.6),
            mk("rcm", "perfect"),
            mk("rcm", "perfect", error_scale=deg, servo_delay=3 * T),
            mk("rcm", "perfect", error_scale=deg, servo_delay=3 * T, force=0.5),
            mk("rcm", "human"),
            mk("rcm", "human", error_scale=deg),
        )
    if grid != "full":
        raise ValueError(f"grid={grid!r} is not one of ('full', 'coarse')")
    out = []
    frame = 1.0 / 30.0
    # path, perfect user: servo delay x camera latency x force x c_tau
    for sd in (0.0, T, 3 * T):
        for lat in (0.0, frame, 2 * frame):
            for F in (1.0, 2.0, 4.0):
                for ct in (0.0, 0.3, 0.6):
                    out.append(mk("path", "perfect", servo_delay=sd,
                                  sensor_latency=lat, force=F, c_tau=ct))
    # slower servo (150 Hz: 5 ticks a frame), one tick of delay
    for F in (1.0, 2.0, 4.0):
        out.append(mk("path", "perfect", servo_period=2 * T, servo_delay=2 * T,
                      force=F))
    # path, human: human delay x camera latency x human gain x c_tau x force
    for hd in (0.1, 0.15, 0.25):
        for lat in (0.0, frame):
            for Kh in (100.0, 300.0, 1000.0):
                for ct in (0.3, 0.6):
                    for F in (2.0, 4.0):
                        out.append(mk("path", "human", human_delay=hd,
                                      sensor_latency=lat, human_gain=Kh,
                                      c_tau=ct, force=F))
    # cone, perfect user: error unit x servo delay x torque x c_tau
    for es in (1.0, deg):
        for sd in (T, 3 * T, 10 * T):
            for F in (0.2, 0.5, 2.0):
                for ct in (0.0, 0.3):
                    out.append(mk("rcm", "perfect", error_scale=es,
                                  servo_delay=sd, force=F, c_tau=ct))
    # slower servo (100 Hz), one tick of delay
    for es in (1.0, deg):
        for F in (0.2, 2.0):
            out.append(mk("rcm", "perfect", servo_period=3 * T,
                          servo_delay=3 * T, sensor_period=3 * T,
                          error_scale=es, force=F))
    # cone, human: human delay x error unit x human gain x c_tau
    for hd in (0.1, 0.15, 0.25):
        for es in (1.0, deg):
            for Kh in (0.2, 1.0):
                for ct in (0.3, 0.6):
                    out.append(mk("rcm", "human", human_delay=hd,
                                  error_scale=es, human_gain=Kh, c_tau=ct))
    # cases the validation must exclude, with their reasons
    out.append(mk("path", "human", c_tau=1.0, label="c_tau=1 (no fixture loop)"))
    out.append(mk("rcm", "human", c_tau=1.0, label="c_tau=1 (no fixture loop)"))
    out.append(mk("rcm", "human", human_gain=3.4, c_tau=0.6,
                  label="two stable pieces"))
    return tuple(out)
