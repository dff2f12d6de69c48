r"""The admittance controller's own dynamics in the simulator (issue 13).

:class:`Controller` holds the three elements; each is off by default, and
then the simulator runs today's model bitwise:

``force_filter_hz`` (Hz, None = off)
    first-order low-pass on the sensed force, exact zero-order hold
    ``y[k] = y[k-1] + (1 - exp(-2 pi f_c T)) (f[k] - y[k-1])``, started at
    the first reading.  Frame: on the path the base frame; on the cone the
    frame turned by the tool's azimuth about the cone axis (the readings of a
    tool-mounted sensor turn with the tool; in that frame the push about the
    cone axis is constant and the corrective torque about the azimuthal
    direction is a scalar).  The operator's force only (the perfect user's
    push is a constant along ``D``).
``virtual_mass`` (kg; kg m^2 on the cone; 0 = off)
    ``m_v dv/dt + v / c_dir = f`` along each direction of eq. (8), the exact
    update over a tick with ``f`` and ``D_g`` held:
    ``v[k] = v* + Phi (v[k-1] - v*)``, ``v* = Y(D_g) f`` (the massless law),
    ``Phi = e_1 [D_g] + e_2 <D_g>``, ``e_1 = exp(-T/(m_v c))``, ``e_2 =
    exp(-T/(m_v c c_tau))`` (0 for ``c_tau = 0``).  The rendered velocity
    is stored in the same frame as the filter's state.
``velocity_bandwidth_hz`` (Hz, None = ideal)
    the robot's velocity loop, ``models.robot.Robot.velocity_lag = 1/(2 pi
    f_v)`` (base-frame twists, ``vlag += alpha (v[k-d] - vlag)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._checks import check_range

__all__ = ["Controller", "MIN_LAG_HZ"]

#: Smallest force-filter cut-off and velocity-loop bandwidth (Hz): a lag
#: slower than this (a time constant of 1.8 days) passes nothing within any
#: run or analysis horizon, and its per-tick gain ``2 pi f T`` (6e-9 at the
#: paper's 300 Hz) stays far above the subnormal range in which the
#: eigenvalue solvers stop converging (``force_filter_hz=1e-300``).
MIN_LAG_HZ = 1e-6


def _positive_or_none(value, name, unit):
    if value is None:
        return None
    a = check_range(value, name, MIN_LAG_HZ, None, lo_open=False, hi_open=True,
                    unit=unit)
    if a.ndim:
        raise ValueError(f"{name} must be a scalar (got shape {a.shape})")
    return float(a)


@dataclass(frozen=True)
class Controller:
    """Controller elements of the simulator (module docstring).

    Parameters
    ----------
    force_filter_hz : float or None
        Force filter cut-off (Hz, > 0); None = no filter.
    virtual_mass : float
        Rendered mass (kg; kg m^2 on the cone), >= 0; 0 = pure admittance.
    velocity_bandwidth_hz : float or None
        Velocity-loop bandwidth (Hz, > 0); None = ideal.
    task : {"path", "rcm"}
        For the unit in error messages.

    Examples
    --------
    >>> ctl = Controller(force_filter_hz=5.0)
    >>> round(ctl.filter_gain(1/300), 6)
    0.099423
    """

    force_filter_hz: float = None
    virtual_mass: float = 0.0
    velocity_bandwidth_hz: float = None
    task: str = "path"

    def __post_init__(self):
        object.__setattr__(self, "force_filter_hz", _positive_or_none(
            self.force_filter_hz, "force_filter_hz", "Hz"))
        object.__setattr__(self, "velocity_bandwidth_hz", _positive_or_none(
            self.velocity_bandwidth_hz, "velocity_bandwidth_hz", "Hz"))
        vm = check_range(0.0 if self.virtual_mass is None else
                         self.virtual_mass, "virtual_mass", 0.0, None,
                         lo_open=False, hi_open=True,
                         unit="kg" if self.task == "path" else "kg m^2")
        if vm.ndim:
            raise ValueError(f"virtual_mass must be a scalar (got shape "
                             f"{vm.shape})")
        object.__setattr__(self, "virtual_mass", float(vm))

    @property
    def filters(self):
        """True when the force filter is on."""
        return self.force_filter_hz is not None

    @property
    def has_mass(self):
        """True when the virtual mass is on."""
        return self.virtual_mass > 0

    @property
    def velocity_lag(self):
        """Time constant of the velocity loop (s), 0 when ideal."""
        if self.velocity_bandwidth_hz is None:
            return 0.0
        return 1.0 / (2.0 * math.pi * self.velocity_bandwidth_hz)

    def filter_gain(self, T):
        """``beta_f = 1 - exp(-2 pi f_c T)`` (1 without filter)."""
        if self.force_filter_hz is None:
            return 1.0
        return -math.expm1(-2.0 * math.pi * self.force_filter_hz * T)

    def mass_factors(self, T, c, c_tau):
        """``(e_1, e_2)`` arrays of the virtual mass's exponential."""
        m = self.virtual_mass
        c = np.asarray(c, dtype=float)
        ct = np.asarray(c_tau, dtype=float)
        e1 = np.exp(-T / (m * c))
        tau2 = m * c * ct
        e2 = np.where(tau2 > 0, np.exp(-T / np.where(tau2 > 0, tau2, 1.0)),
                      0.0)
        return e1, e2


def _mass_step(v_old, vstar, gu, e1, e2):
    """``v* + Phi (v_old - v*)``, ``Phi = e2 I + (e1 - e2) [D_g]``; ``gu``
    the unit ``D_g`` (component-first arrays ``(m, B)``)."""
    dv = v_old - vstar
    proj = gu * np.sum(gu * dv, axis=0)
    return vstar + e2 * dv + (e1 - e2) * proj


def _rotate_z(vec, ang):
    """Rotate the rows 3..5 (or 0..2 of a 3-vector) about base z by ``ang``."""
    out = vec.copy()
    ca, sa = np.cos(ang), np.sin(ang)
    out[0] = ca * vec[0] - sa * vec[1]
    out[1] = sa * vec[0] + ca * vec[1]
    return out


def _dg_unit(f, d, k_d, terms):
    """Unit closed-loop direction ``D_g`` of eq. (11) as
    :func:`models.fixture._velocity_single` forms it (zero where it
    vanishes)."""
    from .fixture import _EPS, _dot_c, _norm_c, _unit_c

    du = terms[0]
    fD = du * _dot_c(du, f)
    uK, k1, kb = terms[1], terms[2], terms[3]
    fn = _norm_c(f)
    g = k1 * fD + (k_d * fn) * uK
    zero = _norm_c(g) <= (len(f) * _EPS) * (fn * kb)
    gu = _unit_c(g)
    return gu * ~zero if zero.any() else gu
