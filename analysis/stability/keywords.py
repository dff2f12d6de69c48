"""The linear model's keywords, the scannable parameters, and a design's plant.

:data:`DESIGN_KEYWORDS`, :data:`MODEL_KEYWORDS`, :data:`SCAN_PARAMETERS`
with their admissible ranges and steps, and the checked keywords of a
design (:func:`_design`) with its plant (:func:`_plant`).
"""

from __future__ import annotations

import math

import numpy as np

from models.params import ARM_KEYWORDS, CONTROLLER_KEYWORDS, paper_design

from .._common import _spectral_radius

__all__ = ["DESIGN_KEYWORDS", "MODEL_KEYWORDS", "SCAN_PARAMETERS"]


#: The keywords of :func:`symbolic.closed_loop` (``task`` and ``user`` aside).
DESIGN_KEYWORDS = (
    "c", "c_tau", "k_d", "force", "servo_period", "servo_delay",
    "sensor_period", "sensor_latency", "human_gain", "human_delay",
    "error_scale",
)


#: Every keyword of the linear model: :data:`DESIGN_KEYWORDS` and the
#: operator's optional arm impedance (:data:`models.params.ARM_KEYWORDS`)
#: and the controller's own dynamics
#: (:data:`models.params.CONTROLLER_KEYWORDS`).
MODEL_KEYWORDS = DESIGN_KEYWORDS + ARM_KEYWORDS + CONTROLLER_KEYWORDS


#: Keywords that may be arrays in :func:`symbolic.plant_arrays`.
_ARRAY_KEYWORDS = ("c", "c_tau", "k_d", "force", "human_gain", "error_scale")


#: Continuous parameters and their admissible ranges ``(lo, hi)``.
_CONTINUOUS = {
    "k_d": (0.0, 1.0),
    "force": (0.0, math.inf),
    "c_tau": (0.0, 1.0),
    "human_gain": (0.0, math.inf),
    "error_scale": (0.0, math.inf),
    "c": (0.0, math.inf),
}


#: Delay parameters and the keyword of their step (a tick or a frame).
_DELAYS = {
    "servo_delay": "servo_period",
    "human_delay": "servo_period",
    "sensor_latency": "sensor_period",
}


#: Every parameter :func:`stable_intervals` can scan.
SCAN_PARAMETERS = tuple(_CONTINUOUS) + tuple(_DELAYS)


#: Boundary tolerance: absolute in ``k_d``, relative for other parameters.
_TOL = 1e-9


#: Default number of grid points of the ``"grid+brentq"`` fallback.
_GRID_SIZE = 2001


def _design(task, user, params, *, func, exclude=()):
    """Fill the model keywords from :func:`paper_design`; reject unknowns."""
    for key in params:
        if key not in MODEL_KEYWORDS or key in exclude:
            extra = f" ({func}() scans it)" if key in exclude else ""
            raise TypeError(
                f"{func}() got an unexpected keyword argument {key!r}{extra}")
    design = paper_design(task, user)
    design.update(params)
    for key in exclude:
        design.pop(key, None)
    return design


def _plant(task, user, design, **override):
    import symbolic

    from ..coupled import closed_arrays, is_coupled

    kw = dict(design)
    kw.update(override)
    if is_coupled(task, user):  # the m x m closed loop (analysis.coupled)
        return closed_arrays(task, user, **kw)
    return symbolic.plant_arrays(task, user, kind="closed", **kw)


def _rho_function(task, user, design, param):
    """``rho(values)``: spectral radius of the plant at parameter values."""

    def rho_at(values):
        values = np.asarray(values, dtype=float)
        if values.size == 0:
            return np.zeros(0)
        return _spectral_radius(_plant(task, user, design, **{param: values}).A)

    return rho_at
