r"""Exact stable sets of the linearised fixture loop in ``k_d`` and other
scalar parameters.

The paper chose ``k_d`` by trial and error (section IV.B) and left "a
thorough stability analysis ... to ground choices such as loop gains" open
(section VI).  This module answers the question for the canonical linear
model of :func:`symbolic.closed_loop`: on which sub-intervals of
``[0, 1)`` is the closed loop asymptotically stable (spectral radius of the
closed-loop matrix < 1)?

Method: D-decomposition
-----------------------
``k_d`` enters the loop only through the fixture loop gain
``a = c (1 - c_tau) F s g`` with ``g = k_d / (1 - k_d)`` (eq. 11
linearised), and the fixture input is one scalar channel, so the (lifted)
closed-loop matrix is affine and of rank one in ``g``:

.. math::

    A(g) = A_0 + g\, u v', \qquad
    \det(zI - A(g)) = \det(zI - A_0)\,\bigl(1 - g\,Q(z)\bigr), \quad
    Q(z) = v'(zI - A_0)^{-1} u .

This is *checked* numerically on the plant matrices (at four gains), not
assumed.  A closed-loop root crosses the unit circle at ``z = e^{jw}`` only
where ``Q(e^{jw})`` is real, including ``w = 0`` and ``w = pi``, and then at
``g = 1/Q(e^{jw})``.  The frequencies are the unit-circle eigenvalues of a
linear pencil of size ``2n + 1`` whose determinant is
``det(zI - A0) det(I - z A0) (Q(z) - Q(1/z))``, polished by Newton's method
on ``Im Q``; the gains are mapped to ``k_d = g / (1 + g)``.  Between two
consecutive crossing values the number of unstable roots is constant, so
each candidate piece is confirmed by the eigenvalues of the plant at its
midpoint, and every finite boundary is located independently by
:func:`scipy.optimize.brentq` on ``spectral radius - 1`` (the two agree to
about 1e-13 in ``k_d``; the result records the largest difference).

The same method runs for any other scalar parameter in which the closed-loop
matrix is affine and of rank one, which is checked numerically on the plant
for every call (on the path: ``force`` and ``error_scale`` always, ``c``,
``c_tau`` and ``human_gain`` when the loop is not lifted, ``N = 1``; on the
RCM cone ``force`` and ``c`` also set the turn ``alpha = c F T`` of the
rotating error frame, :func:`symbolic.derive.rotating_frame`, so they are not
affine there).

Where the parameter is not affine, the cone's closed form of the rotation
factor ``kappa(A) = cos((A + 1/2) alpha) sin(alpha/2) / (alpha/2)`` gives the
characteristic polynomial as an explicit function of ``force`` or ``c``
(``N = 1``, any user; the perfect user at any ``N``), and a *certified* scan
runs (method ``"rouche"``, :mod:`analysis._paramscan`): cells on which
Rouche's theorem proves that no root reaches the unit circle, bisected down
to the tolerance at the boundaries, each run of cells classified by the
plant's eigenvalues.  When the loop is periodic in the parameter (the
perfect user, or ``c`` with the operator: period ``2 pi / (c T)`` in force)
the result gives the pieces of one period and the period; otherwise the
searched range is finite (four rotation periods when the request is
unbounded) and the result says that nothing is claimed above it.  Only
without a closed form (the lifted loop with the operator in ``c``,
``c_tau``, ``human_gain``) does an uncertified eigenvalue grid run (method
``"grid+brentq"``, ``certified=False``, its spacing in ``resolution``, a
finite searched range, a :class:`StabilityWarning`).  Delays
(``servo_delay``, ``sensor_latency``, ``human_delay``) take whole ticks or
frames: they are enumerated exactly (method ``"enumeration"``).

Ends of the pieces: an interior end is a unit-circle crossing (spectral
radius 1) and is open; an end of the range belongs to its piece when the
parameter is admissible there and the loop is stable there
(:attr:`StableSet.closed`; ``k_d = 0`` on the path with the operator:
``[0, 0.1934)``).

Keywords not given take the paper's documented defaults,
:func:`models.params.paper_design` ``(task, user)``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from models.params import ARM_KEYWORDS, CONTROLLER_KEYWORDS, paper_design

from ._common import (
    _affine_rank_one,
    _circle_crossings,
    _g_from_kd,
    _kd_from_g,
    _pieces_from_breaks,
    _spectral_radius,
    _STRUCTURE_RTOL,
)

__all__ = [
    "ARM_CAVEAT",
    "Crossing",
    "StableSet",
    "StableKdBatch",
    "StabilityWarning",
    "stable_kd_intervals",
    "stable_intervals",
    "stable_kd_intervals_batch",
    "DESIGN_KEYWORDS",
    "MODEL_KEYWORDS",
    "SCAN_PARAMETERS",
]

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


class StabilityWarning(UserWarning):
    """A fallback method ran, or two independent checks disagreed."""


@dataclass(frozen=True)
class Crossing:
    """A parameter value at which a closed-loop root is on the unit circle.

    Attributes
    ----------
    value : float
        Parameter value (``k_d``, or the scanned parameter in its unit).
    frequency : float
        ``angle(z) / dt`` in ``[0, pi/dt]`` (rad/s).
    z : complex
        The unit-circle root (upper half plane; its conjugate is a root too).
    boundary : bool
        True if the value is an end of a stable piece.
    """

    value: float
    frequency: float
    z: complex
    boundary: bool = False


@dataclass(frozen=True)
class StableSet:
    """Stable set of the closed loop in one scalar parameter.

    Attributes
    ----------
    parameter : str
        The scanned keyword (``"k_d"``, ``"force"``, ``"servo_delay"``, ...).
    intervals : tuple of (float, float)
        The stable pieces, sorted.  Continuous parameters: maximal intervals
        ``(lo, hi)`` on which the spectral radius is < 1, open unless
        :attr:`closed` says otherwise.  Delays: closed runs ``[first,
        last]`` (s) of stable whole-step values.  Empty when nothing is
        stable.  With a :attr:`period`, the pieces of one period (the
        :attr:`searched` range); the set repeats with that period.
    method : str
        ``"d-decomposition"``, ``"rouche"`` (the certified scan of the
        cone's closed form, :mod:`analysis._paramscan`), ``"grid+brentq"``
        (not certified) or ``"enumeration"``.
    tolerance : float
        Accuracy of the boundaries: absolute for ``k_d``, relative
        (``tolerance * max(1, |boundary|)``) for other parameters, 0 for
        the exact enumeration.  For ``"grid+brentq"`` the located ends; a
        piece or gap narrower than :attr:`resolution` can be missed there.
    crossings : tuple of Crossing
        Every unit-circle crossing found inside ``bounds`` (D-decomposition)
        or the located boundaries (other methods).
    bounds : (float, float)
        The requested range.
    dt : float
        Sampling time of the (lifted) loop (s).
    design : dict
        The fixed keywords of the model (``task``, ``user`` included).
    grid_size : int or None
        Grid points of the fallback method.
    confirm_max_diff : float
        Largest difference between a boundary and the independent brentq
        root of ``spectral radius - 1`` (nan if none).
    values, stable : tuple or None
        Enumerated delay values (s) and whether each is stable.
    closed : tuple of (bool, bool)
        Per piece, whether its ends belong to it.  An interior end is a
        unit-circle crossing (spectral radius exactly 1) and is open; an
        end is closed only where it is an end of :attr:`searched` at which
        the parameter is admissible and the loop is stable (eigenvalues),
        e.g. ``k_d = 0`` on the path with the operator: ``[0, hi)``.
        Empty means every end open (delays: every end closed).
    certified : bool
        True when every point of every piece farther than ``tolerance``
        from its ends is proved stable and every other point of
        :attr:`searched` farther than ``tolerance`` from a piece is proved
        unstable (D-decomposition, the certified scan, the enumeration).
        False for the grid fallback: see :attr:`resolution`.
    searched : (float, float) or None
        The range the method examined; None means all of ``bounds``.  Above
        ``searched[1]`` nothing is claimed (unless :attr:`period` is set).
    period : float or None
        When set, the loop is exactly periodic in the parameter with this
        period (the cone's rotation per tick, ``2 pi / (c T)`` in force):
        a value is stable iff its image in :attr:`searched` is.
    resolution : float or None
        Grid spacing of the uncertified grid fallback.
    note : str
        What the method claims and what it does not, in words.
    worst : tuple of dict
        For an operator box (:mod:`analysis.robust`): per interior piece end
        ``{"k_d", "end" ("lo"/"hi"), "operator"}``, the operator of the box
        that sets it (a root on the unit circle there).  Empty for a point.
    box : dict or None
        The ranges ``{keyword: (lo, hi)}`` the set holds for (every operator
        in them); None for a point design.
    """

    parameter: str
    intervals: tuple
    method: str
    tolerance: float
    crossings: tuple = ()
    bounds: tuple = (0.0, 1.0)
    dt: float = math.nan
    design: dict = field(default_factory=dict, compare=False)
    grid_size: int | None = None
    confirm_max_diff: float = math.nan
    values: tuple | None = None
    stable: tuple | None = None
    closed: tuple = ()
    certified: bool = True
    searched: tuple | None = None
    period: float | None = None
    resolution: float | None = None
    note: str = ""
    worst: tuple = ()
    box: dict | None = None

    def _ends_closed(self, i):
        if self.method == "enumeration":
            return (True, True)
        if i < len(self.closed):
            return tuple(bool(x) for x in self.closed[i])
        return (False, False)

    def proved_piece(self, value):
        """The stable piece containing ``value`` when its stability is proved.

        A certified set proves its pieces with every interior end moved in
        by :attr:`tolerance` (absolute for ``k_d``, ``tolerance * max(1,
        |end|)`` otherwise): :attr:`certified` claims the points farther
        than the tolerance from a piece's ends.  A value within that band of
        an open end is in a piece (:meth:`piece`) but not proved stable.
        Closed ends (:attr:`closed`: admissible ends of :attr:`searched`
        where the loop is stable) carry no band.

        Returns
        -------
        (float, float) or None
            The piece, or None when ``value`` is in no piece, the set is not
            :attr:`certified`, or ``value`` lies in an end's tolerance band.
        """
        piece = self.piece(value)
        if piece is None or not self.certified:
            return None
        if self.method == "enumeration":
            return piece
        value = float(value)
        lo_s, hi_s = self.searched if self.searched is not None else self.bounds
        if self.period is not None and value > hi_s:
            value = lo_s + math.fmod(value - lo_s, self.period)
        c_lo, c_hi = self._ends_closed(self.intervals.index(piece))
        for end, closed in zip(piece, (c_lo, c_hi)):
            if closed:
                continue
            t = float(self.tolerance)
            if self.parameter != "k_d":
                t *= max(1.0, abs(float(end)))
            if abs(value - float(end)) <= t:
                return None
        return piece

    def piece(self, value):
        """The stable piece containing ``value``, or None.

        Honours closed ends (:attr:`closed`), the :attr:`period` and the
        :attr:`searched` range (outside it: None, nothing is claimed).
        """
        value = float(value)
        if not math.isfinite(value):
            return None
        if not self.bounds[0] <= value <= self.bounds[1]:
            return None
        lo_s, hi_s = self.searched if self.searched is not None else self.bounds
        if self.period is not None and value > hi_s:
            value = lo_s + math.fmod(value - lo_s, self.period)
        elif not lo_s <= value <= hi_s:
            return None
        for i, (lo, hi) in enumerate(self.intervals):
            if self.method == "enumeration":
                if lo - 1e-12 <= value <= hi + 1e-12:
                    return (lo, hi)
                continue
            c_lo, c_hi = self._ends_closed(i)
            if (lo < value or (c_lo and value == lo)) and (value < hi or (c_hi and value == hi)):
                return (lo, hi)
        return None

    def contains(self, value):
        """True if ``value`` lies in a stable piece."""
        return self.piece(value) is not None

    def describe(self, unit=""):
        """One line: the pieces with their ends, the method and its claim."""
        def end(x):
            return "inf" if math.isinf(x) else f"{x:.10g}"

        u = f" {unit}" if unit else ""
        parts = []
        for i, (lo, hi) in enumerate(self.intervals):
            c_lo, c_hi = self._ends_closed(i)
            parts.append(f"{'[' if c_lo else '('}{end(lo)}, {end(hi)}{']' if c_hi else ')'}")
        text = (", ".join(parts) or "none") + u
        if self.period is not None:
            text += f", repeating every {self.period:.10g}{u}"
        elif self.searched is not None:
            text += f" (searched {end(self.searched[0])} to {end(self.searched[1])}{u}" \
                    f"; nothing is claimed above)"
        text += f"; {self.method}, " + ("certified" if self.certified else "NOT certified")
        if self.resolution is not None:
            text += f", resolution {self.resolution:.3g}{u}"
        if self.box:
            rng = ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in self.box.items())
            text += f"; for every operator in {rng}"
            for w in self.worst:
                op = ", ".join(f"{k}={v:.6g}" for k, v in w["operator"].items())
                text += f"; {w['k_d']:.10g} set by {op}"
        return text

    def to_dict(self):
        """JSON-ready dict (infinities as None)."""
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {
            "parameter": self.parameter,
            "intervals": [[num(lo), num(hi)] for lo, hi in self.intervals],
            "closed": [list(self._ends_closed(i)) for i in range(len(self.intervals))],
            "method": self.method,
            "certified": bool(self.certified),
            "tolerance": self.tolerance,
            "bounds": [num(self.bounds[0]), num(self.bounds[1])],
            "searched": (None if self.searched is None
                         else [num(self.searched[0]), num(self.searched[1])]),
            "period": num(self.period),
            "resolution": num(self.resolution),
            "note": self.note,
            "dt": num(self.dt),
            "grid_size": self.grid_size,
            "confirm_max_diff": num(self.confirm_max_diff),
            "box": (None if self.box is None
                    else {k: [float(lo), float(hi)] for k, (lo, hi) in self.box.items()}),
            "worst": [{"k_d": float(w["k_d"]), "end": w["end"],
                       "operator": dict(w["operator"])} for w in self.worst],
            "crossings": [
                {self.parameter: num(c.value), "frequency_rad_s": c.frequency,
                 "z": [c.z.real, c.z.imag], "boundary": c.boundary}
                for c in self.crossings
            ],
        }


# --------------------------------------------------------------------------
# keyword handling
# --------------------------------------------------------------------------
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

    from .coupled import closed_arrays, is_coupled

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


# --------------------------------------------------------------------------
# continuous parameters
# --------------------------------------------------------------------------
def _identity(x):
    return np.asarray(x, dtype=float)


def _gain_map(param, nominal):
    """Affine gain variable of a parameter: ``(to_gain, from_gain, samples)``.

    ``samples`` are four admissible parameter values (the first is the
    reference of the affine model) at which the structure is checked.
    """
    if param == "k_d":
        return _g_from_kd, _kd_from_g, np.array([0.0, 0.5, 0.2, 0.75])
    if param == "c_tau":
        return _identity, _identity, np.array([0.0, 1.0, 0.25, 0.75])
    # the structure is checked far from the nominal value too: a weak
    # nonlinearity at the nominal value (the cone's kappa(0) = sin(a)/a at
    # a = c F T = 0.003) passes a check on nearby samples only
    if param == "human_gain":
        s = nominal if nominal > 0 else 1.0
        return _identity, _identity, np.array([0.0, s, 0.25 * s, 3.0 * s, 41.0 * s,
                                               997.0 * s])
    s = nominal  # force, error_scale, c: open at 0
    return _identity, _identity, np.array([s, 2.0 * s, 0.5 * s, 3.0 * s, 37.0 * s,
                                           1013.0 * s])


def _rel(param, b):
    """Scale of the tolerance at boundary ``b``."""
    return 1.0 if param == "k_d" else max(1.0, abs(b))


def _brentq_boundary(rho_at, b, gap_lo, gap_hi, scale):
    """Root of ``rho - 1`` in a small bracket around ``b`` (nan if none)."""
    from scipy.optimize import brentq

    delta = min(1e-6 * scale, 0.45 * gap_lo, 0.45 * gap_hi)
    if not delta > 0:
        return math.nan

    def f(x):
        return float(rho_at(np.array([x]))[0]) - 1.0

    x0, x1 = b - delta, b + delta
    if not f(x0) * f(x1) < 0:
        return math.nan
    return brentq(f, x0, x1, xtol=1e-15 * max(1.0, abs(b)),
                  rtol=4 * np.finfo(float).eps, maxiter=200)


def _moving_frame(task, user):
    """True when the loop has the per-tick factors of a moving error frame
    (the cone; a fixture whose reference moves, e.g. a circle)."""
    if isinstance(task, str) and task in ("rcm", "path"):
        return task == "rcm"
    from symbolic.plants import _moving_frame as moving

    return moving(task, user)


def _d_decomposition(task, user, design, param, nominal, bounds, rho_at):
    """D-decomposition in ``param``; None if not affine and rank one."""
    if param in ("force", "c") and _moving_frame(task, user):
        # alpha = c F T sets the rotation factors kappa (DERIVATION.md
        # section 6; a fixture's moving reference, e.g. a circle's c F T / R):
        # never affine, however weakly curved at the nominal
        return None
    to_gain, from_gain, samples = _gain_map(param, nominal)
    pa = _plant(task, user, design, **{param: samples})
    gains = to_gain(samples)
    A0, u, v, aerr, rerr = _affine_rank_one(pa.A[None], gains)
    if not (aerr[0] < _STRUCTURE_RTOL and rerr[0] < _STRUCTURE_RTOL):
        return None
    lo, hi = bounds
    scale = 1.0 if param == "k_d" else max(abs(nominal), 1.0)
    cross = []
    if np.any(u):  # else the parameter does not enter the loop
        _, w, gam, z = _circle_crossings(A0, u, v)
        vals = from_gain(gains[0] + gam)
        # a crossing at the range end is the end itself; only the rounding of
        # gains[0] + gam (0 for k_d, whose reference gain is 0) is snapped,
        # never a small crossing of a large loop gain (k_d* ~ 5e-13 at 1e12 N)
        eps64 = 64 * np.finfo(float).eps
        snap_lo = eps64 * max(abs(float(gains[0])), abs(lo))
        snap_hi = eps64 * max(abs(float(gains[0])), abs(hi)) if math.isfinite(hi) else 0.0
        cross = [(float(x), float(wi), complex(zi))
                 for x, wi, zi in zip(vals, w, z)
                 if np.isfinite(x) and lo + snap_lo < x
                 and (x < hi - snap_hi if math.isfinite(hi) else True)]
    breaks = [c[0] for c in cross]
    pieces = _pieces_from_breaks(breaks, lo, hi, rho_at, scale=scale)
    # locate every finite boundary independently (brentq on rho - 1)
    pts = np.unique(np.array([lo, hi] + breaks, dtype=float))
    diffs = []
    for piece in pieces:
        for b in piece:
            if b in (lo, hi):
                continue
            j = int(np.searchsorted(pts, b))
            gap_lo = b - pts[j - 1] if j > 0 else math.inf
            gap_hi = pts[j + 1] - b if j + 1 < pts.size else math.inf
            r = _brentq_boundary(rho_at, b, gap_lo, gap_hi, scale)
            if math.isfinite(r):
                diffs.append(abs(r - b) / _rel(param, b))
    ends = {b for p in pieces for b in p}
    crossings = tuple(
        Crossing(value=x, frequency=w / pa.dt, z=z, boundary=x in ends)
        for x, w, z in sorted(cross))
    confirm = max(diffs) if diffs else math.nan
    return pieces, crossings, confirm, pa.dt


def _admissible(param, x):
    """True when the model accepts ``param = x`` (a range end may be open)."""
    if not math.isfinite(x):
        return False
    if x == 0.0 and param in ("force", "c", "error_scale"):
        return False
    return not (param == "k_d" and x >= 1.0)


def _closed_ends(param, pieces, searched, rho_at):
    """Per piece ``(lo closed, hi closed)``: only an admissible, stable end
    of the searched range belongs to its piece (an interior end is a
    unit-circle crossing, spectral radius 1)."""
    lo_s, hi_s = searched
    out = []
    for a, b in pieces:
        ends = []
        for x, at in ((a, lo_s), (b, hi_s)):
            ends.append(bool(x == at and _admissible(param, x)
                             and float(rho_at(np.array([x]))[0]) < 1.0))
        out.append(tuple(ends))
    return tuple(out)


def _spot_check(param, pieces, rho_at):
    """Defence in depth for the D-decomposition: the spectral radius at seven
    interior points of every piece (a crossing the pencil missed would leave
    an unstable stretch inside a piece).  Returns ``(value, rho)`` of the
    first failure, or None."""
    t = np.array([0.02, 0.1, 0.25, 0.5, 0.75, 0.9, 0.98])
    pts = []
    for a, b in pieces:
        if math.isinf(b):
            base = max(abs(a), 1.0)
            pts.append(a + base * np.array([0.1, 1.0, 10.0, 1e3, 1e6]))
        elif b > a:
            pts.append(a + (b - a) * t)
    if not pts:
        return None
    x = np.concatenate(pts)
    x = x[[_admissible(param, v) for v in x]]
    if x.size == 0:
        return None
    rho = np.asarray(rho_at(x))
    bad = np.nonzero(rho > 1.0 + 1e-12)[0]  # clearly unstable, not rounding
    return None if bad.size == 0 else (float(x[bad[0]]), float(rho[bad[0]]))


def _default_search_hi(lo, nominal):
    """Upper end of the searched range of the grid fallback on ``(lo, inf)``."""
    return lo + 100.0 * max(abs(nominal), 1e-300)


def _grid_brentq(task, user, design, param, nominal, searched, rho_at, grid_size):
    """Fallback: uniform eigenvalue grid on the finite ``searched`` range,
    brentq at sign changes, eigenvalue confirmation (not certified)."""
    from scipy.optimize import brentq

    lo, hi = searched
    x = np.linspace(lo, hi, grid_size)
    if not _admissible(param, x[0]):
        x[0] = lo + 0.5 * (x[1] - x[0])
    if not _admissible(param, x[-1]):
        x[-1] = hi - 0.5 * (x[-1] - x[-2])
    rho = np.concatenate([rho_at(x[i:i + 256]) for i in range(0, x.size, 256)])
    stable = rho < 1.0

    def f(s):
        return float(rho_at(np.array([s]))[0]) - 1.0

    def root(a, b):
        return float(brentq(f, a, b, xtol=1e-15 * max(1.0, abs(b)),
                            rtol=4 * np.finfo(float).eps, maxiter=200))

    pieces = []
    i = 0
    while i < x.size:
        if not stable[i]:
            i += 1
            continue
        j = i
        while j + 1 < x.size and stable[j + 1]:
            j += 1
        a = lo if i == 0 else root(x[i - 1], x[i])
        b = hi if j == x.size - 1 else root(x[j], x[j + 1])
        pieces.append((float(a), float(b)))
        i = j + 1
    crossings = []
    dt = _plant(task, user, design, **{param: x[:1]}).dt
    for e in sorted({e for p in pieces for e in p if e not in (lo, hi)}):
        lam = np.linalg.eigvals(_plant(task, user, design, **{param: np.array([e])}).A[0])
        zc = lam[np.argmax(np.abs(lam))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=e, frequency=abs(np.angle(zc)) / dt, z=zc,
                                  boundary=True))
    resolution = float(x[1] - x[0]) if x.size > 1 else math.nan
    return pieces, tuple(crossings), dt, resolution


def _certified(task, user, design, param, bounds, rho_at, fam):
    """The certified scan of :mod:`analysis._paramscan` on ``bounds``.

    Returns ``(pieces, crossings, searched, period, tolerance, confirm,
    dt)``.  With a period and an unbounded (or more than 64 periods long)
    range, the pieces of one period ``(lo, lo + period)``.
    """
    from . import _paramscan

    lo, hi = bounds
    period = fam.period
    if period is not None and (math.isinf(hi) or hi - lo > 64 * period):
        searched = (lo, lo + period)
    elif math.isinf(hi):
        # not periodic (the operator's term decays like 1/x): four periods
        # of the rotation, and nothing is claimed above
        searched = (lo, lo + 4 * 2 * np.pi / fam.gamma)
    else:
        searched = (lo, hi)
    pieces, width, clusters = _paramscan._certified_scan(fam, searched[0], searched[1],
                                                         rho_at, _TOL)
    # ends within one boundary cluster of the range ends are the range ends
    out = []
    for a, b in pieces:
        for c0, c1 in clusters:
            if c0 == searched[0] and a == c1:
                a = searched[0]
            if c1 == searched[1] and b == c0:
                b = searched[1]
        out.append((a, b))
    # independent check: brentq on rho - 1 next to every interior end
    diffs = []
    for a, b in out:
        for e in (a, b):
            if e in searched:
                continue
            sc = max(1.0, abs(e))
            r = _brentq_boundary(rho_at, e, 4 * _TOL * sc, 4 * _TOL * sc, sc)
            if math.isfinite(r):
                diffs.append(abs(r - e) / sc)
    dt = _plant(task, user, design, **{param: np.array([0.5 * (searched[0] + searched[1])])}).dt
    crossings = []
    for e in sorted({e for p in out for e in p if e not in searched}):
        lam = np.linalg.eigvals(_plant(task, user, design, **{param: np.array([e])}).A[0])
        zc = lam[np.argmin(np.abs(np.abs(lam) - 1.0))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=e, frequency=abs(np.angle(zc)) / dt, z=zc,
                                  boundary=True))
    tolerance = max(_TOL, width)
    confirm = max(diffs) if diffs else math.nan
    return out, tuple(crossings), searched, period, tolerance, confirm, dt


def _check_bounds(param, bounds):
    lo_ok, hi_ok = _CONTINUOUS[param]
    if bounds is None:
        return (lo_ok, hi_ok)
    try:
        lo, hi = float(bounds[0]), float(bounds[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"bounds={bounds!r} must be a pair (lo, hi)") from exc
    if not lo_ok <= lo < hi <= hi_ok:
        raise ValueError(f"bounds={bounds!r} for {param} must satisfy "
                         f"{lo_ok:g} <= lo < hi <= {hi_ok:g}")
    return (lo, hi)


def _continuous(param, task, user, design, nominal, bounds, grid_size, stacklevel):
    from .coupled import coupled_kd_intervals, is_coupled

    coupled = is_coupled(task, user)
    if coupled and param == "k_d":  # the m x m loop g L_1 (analysis.coupled)
        return coupled_kd_intervals(task, user, design, bounds)
    rho_at = _rho_function(task, user, design, param)
    meta = dict(task=task, user=user, **design)
    res = None if coupled else _d_decomposition(task, user, design, param, nominal,
                                                bounds, rho_at)
    if res is not None:
        pieces, crossings, confirm, dt = res
        if math.isfinite(confirm) and confirm > _TOL:
            warnings.warn(
                f"{param}: a D-decomposition boundary and the brentq root of "
                f"spectral radius - 1 differ by {confirm:.3g} (tolerance "
                f"{_TOL:g})", StabilityWarning, stacklevel=stacklevel + 1)
        missed = _spot_check(param, pieces, rho_at)
        note = ("exact: every unit-circle crossing in the range (D-decomposition), "
                "each piece confirmed by eigenvalues")
        if missed is not None:
            note = (f"NOT certified: the spectral radius is {missed[1]:.6g} at "
                    f"{param} = {missed[0]:.10g} inside a piece (a crossing the "
                    f"pencil missed)")
            warnings.warn(f"{param}: {note}", StabilityWarning, stacklevel=stacklevel + 1)
        return StableSet(parameter=param, intervals=tuple(pieces),
                         method="d-decomposition", tolerance=_TOL,
                         crossings=crossings, bounds=bounds, dt=dt, design=meta,
                         confirm_max_diff=confirm,
                         closed=_closed_ends(param, pieces, bounds, rho_at),
                         certified=missed is None, note=note)
    why_grid = ""
    if coupled:  # certified where the m x m loop is affine in param (analysis.coupled)
        from .coupled import coupled_param_intervals

        got, why_grid = coupled_param_intervals(task, user, design, param, bounds, nominal)
        if got is not None:
            return got
    from . import _paramscan

    fam = None if coupled else _paramscan._closed_form(task, user, design, param)
    if fam is not None:
        lo, hi = bounds
        x_chk = np.array([0.37, 0.71, 1.13]) * (nominal if nominal > 0 else 1.0)
        misfit = _paramscan._check_family(fam, task, user, design, param, x_chk)
        if not misfit < 1e-9:
            fam = None
            warnings.warn(
                f"{param}: the closed form of the rotation factor disagrees with the "
                f"plant (relative {misfit:.3g}); using the uncertified grid",
                StabilityWarning, stacklevel=stacklevel + 1)
    if fam is not None:
        try:
            cert = _certified(task, user, design, param, bounds, rho_at, fam)
        except _paramscan._ScanTooLong as exc:
            cert = None
            warnings.warn(f"{param}: {exc}; using the uncertified grid",
                          StabilityWarning, stacklevel=stacklevel + 1)
    if fam is not None and cert is not None:
        pieces, crossings, searched, period, tol, confirm, dt = cert
        if period is not None:
            note = (f"certified (Rouche on the closed-form characteristic polynomial); "
                    f"the loop is periodic in {param} with period {period:.10g}: "
                    f"pieces of one period")
        elif searched != tuple(bounds):
            note = (f"certified on the searched range {searched[0]:g} to "
                    f"{searched[1]:.10g}; nothing is claimed above it")
        else:
            note = "certified (Rouche on the closed-form characteristic polynomial)"
        return StableSet(parameter=param, intervals=tuple(pieces), method="rouche",
                         tolerance=tol, crossings=crossings, bounds=bounds, dt=dt,
                         design=meta, confirm_max_diff=confirm,
                         closed=_closed_ends(param, pieces, searched, rho_at),
                         certified=True,
                         searched=None if searched == tuple(bounds) else searched,
                         period=period, note=note)
    lo, hi = bounds
    searched = (lo, hi if math.isfinite(hi) else _default_search_hi(lo, nominal))
    warnings.warn(
        f"the closed loop is not affine and rank one in {param} ({task}/{user}) and "
        f"has no closed form here: falling back to an uncertified eigenvalue grid "
        f"of {grid_size} points on {searched[0]:g} to {searched[1]:.6g}; stable "
        f"pieces narrower than the grid spacing, and unstable gaps as narrow, "
        f"can be missed",
        StabilityWarning, stacklevel=stacklevel + 1)
    pieces, crossings, dt, resolution = _grid_brentq(task, user, design, param, nominal,
                                                     searched, rho_at, grid_size)
    note = (f"NOT certified: eigenvalue grid of {grid_size} points, spacing "
            f"{resolution:.3g}; pieces and gaps narrower than that can be missed")
    if why_grid:
        note += f"; no certified route for this coupled fixture: {why_grid}"
    if searched != tuple(bounds):
        note += f"; searched {searched[0]:g} to {searched[1]:.6g}, nothing is claimed above"
    return StableSet(parameter=param, intervals=tuple(pieces), method="grid+brentq",
                     tolerance=_TOL, crossings=crossings, bounds=bounds, dt=dt,
                     design=meta, grid_size=grid_size,
                     closed=_closed_ends(param, pieces, searched, rho_at),
                     certified=False,
                     searched=None if searched == tuple(bounds) else searched,
                     resolution=resolution, note=note)


# --------------------------------------------------------------------------
# delays
# --------------------------------------------------------------------------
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
    values, stable, dt = [], [], math.nan
    for k in ks:
        pa = _plant(task, user, design, **{param: float(k) * step})
        values.append(float(k) * step)
        stable.append(bool(_spectral_radius(pa.A) < 1.0))
        dt = pa.dt
    pieces = []
    for i, (val, s) in enumerate(zip(values, stable)):
        if not s:
            continue
        if i > 0 and stable[i - 1]:
            pieces[-1] = (pieces[-1][0], val)
        else:
            pieces.append((val, val))
    return StableSet(parameter=param, intervals=tuple(pieces), method="enumeration",
                     tolerance=0.0, bounds=(lo, hi), dt=dt,
                     design=dict(task=task, user=user, **design),
                     values=tuple(values), stable=tuple(stable))


# --------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------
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
        a root is on the unit circle, with its frequency (rad/s).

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
    from . import robust

    if robust.is_box(params):  # a coupled fixture's box: analysis.coupled_box
        return _with_arm_caveat(robust.robust_stable_kd(task, user, **params), params)
    design = _design(task, user, params, func="stable_kd_intervals",
                     exclude=("k_d",))
    return _with_arm_caveat(
        _continuous("k_d", task, user, design, 0.0, (0.0, 1.0), _GRID_SIZE, stacklevel=2),
        params)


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
    return _continuous(param, task, user, design, nominal, bnds, int(grid_size),
                       stacklevel=2)


# --------------------------------------------------------------------------
# batch
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class StableKdBatch:
    """Stable ``k_d`` sets at many parameter points.

    Attributes
    ----------
    shape : tuple
        Broadcast shape of the array keywords.
    intervals : ndarray of object, shape ``shape``
        Each entry a tuple of open pieces ``(lo, hi)`` of ``[0, 1)``.
    method : str
        ``"d-decomposition"`` (batched); for a coupled fixture ``"per point,
        m x m loop (analysis.coupled): ..."`` with the per-point methods (its
        loop has no rank-one pencil: every point is redone, ``fallback``).
    tolerance : float
        1e-9 in ``k_d``: every finite boundary ``b`` is checked by
        eigenvalues, spectral radius < 1 at ``b -/+ tolerance/2`` inside and
        > 1 outside.
    n_fallback : int
        Points that failed a batched check and were redone one by one with
        :func:`stable_kd_intervals`.
    closed_at_zero : ndarray of bool, shape ``shape``, or None
        Where the first piece is ``[0, hi)``: the loop is stable at
        ``k_d = 0`` (eigenvalues), as :attr:`StableSet.closed`.
    certified : ndarray of bool, shape ``shape``, or None
        True where every batched check passed; at a point redone by
        :func:`stable_kd_intervals`, that result's
        :attr:`StableSet.certified` (False: its spot check found an unstable
        point inside a piece).
    fallback : ndarray of bool, shape ``shape``, or None
        The points redone one by one (``n_fallback`` of them).
    """

    shape: tuple
    intervals: np.ndarray
    method: str
    tolerance: float
    n_fallback: int = 0
    closed_at_zero: np.ndarray | None = None
    certified: np.ndarray | None = None
    fallback: np.ndarray | None = None

    def upper_limit(self, k_d):
        """Upper end of the piece containing ``k_d`` at each point (nan if unstable).

        ``k_d = 0`` belongs to a piece ``[0, hi)`` where :attr:`closed_at_zero`.
        """
        out = np.full(self.shape, np.nan)
        for i in np.ndindex(*self.shape):
            for lo, hi in self.intervals[i]:
                at0 = (k_d == 0.0 == lo and self.closed_at_zero is not None
                       and bool(self.closed_at_zero[i]))
                if lo < k_d < hi or at0:
                    out[i] = hi
        return out


def _batch_arrays(task, user, params):
    design = _design(task, user, params, func="stable_kd_intervals_batch",
                     exclude=("k_d",))
    arrays = {k: np.asarray(design[k], dtype=float) for k in _ARRAY_KEYWORDS
              if k in design}
    shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    flat = {k: np.broadcast_to(a, shape).reshape(-1) for k, a in arrays.items()}
    scalars = {k: v for k, v in design.items() if k not in arrays}
    return shape, flat, scalars


def _batch_rho(task, user, scalars, arr, pts, kds):
    """Spectral radius of the plant at points ``pts`` and gains ``kds``."""
    if pts.size == 0:
        return np.zeros(0)
    return _spectral_radius(_plant(task, user, scalars, k_d=kds,
                                   **{k: a[pts] for k, a in arr.items()}).A)


def _family_factor(A0, u, v, rtol=1e-10):
    """``beta`` with ``u_i v_i' = beta_i u_0 v_0'`` and ``A0_i = A0_0``, or None.

    Points of a batch that differ only by a positive factor on the fixture
    loop gain (a force or ``error_scale`` sweep on the path, say) share the
    loop's shape and so its crossing frequencies; their crossing gains are
    those of the first point divided by ``beta_i``.  Checked to ``rtol``
    (Frobenius norms of the rank-one terms and of ``A0``); None when any
    point is not such a multiple.
    """
    if A0.shape[0] < 2:
        return None
    scale = max(1.0, float(np.abs(A0[0]).max()))
    if np.abs(A0 - A0[:1]).max() > rtol * scale:
        return None
    uu = np.einsum("bi,i->b", u, u[0])
    vv = np.einsum("bi,i->b", v, v[0])
    n0 = float(u[0] @ u[0]) * float(v[0] @ v[0])
    if not n0 > 0:
        return None
    beta = uu * vv / n0
    M = np.einsum("bi,bj->bij", u, v)
    resid = np.linalg.norm((M - beta[:, None, None] * M[:1]).reshape(len(M), -1),
                           axis=1)
    size = np.linalg.norm(M.reshape(len(M), -1), axis=1)
    if not (np.all(beta > 0) and np.all(resid <= rtol * size)):
        return None
    return beta


def _batch_pieces(task, user, scalars, arr, b, idx, kd_c):
    """Stable pieces of ``b`` points from their crossings (vectorised).

    Returns flat arrays ``(point, lo, hi)`` of the pieces, sorted.
    """
    order = np.lexsort((kd_c, idx))
    idx, kd_c = idx[order], kd_c[order]
    keep = np.ones(idx.size, dtype=bool)
    keep[1:] = ~((idx[1:] == idx[:-1]) & (kd_c[1:] - kd_c[:-1] <= 1e-15))
    idx, kd_c = idx[keep], kd_c[keep]
    counts = np.bincount(idx, minlength=b)
    # edges per point: 0, breaks..., 1 -> flat array with point labels
    n_edges = counts + 2
    first = np.concatenate([[0], np.cumsum(n_edges)[:-1]])
    E = np.empty(int(n_edges.sum()))
    P = np.repeat(np.arange(b), n_edges)
    is_end = np.zeros(E.size, dtype=bool)
    is_end[first] = True
    is_end[first + n_edges - 1] = True
    E[first] = 0.0
    E[first + n_edges - 1] = 1.0
    E[~is_end] = kd_c
    # sub-intervals: consecutive edges of the same point
    sub = np.nonzero(P[:-1] == P[1:])[0]
    left, right, sp = E[sub], E[sub + 1], P[sub]
    stable = _batch_rho(task, user, scalars, arr, sp, 0.5 * (left + right)) < 1.0
    # a sub-interval continues the previous one if both are stable, they
    # belong to the same point and the shared breakpoint is clearly stable
    # (a spurious candidate); a root touching the circle keeps the split
    cont = np.zeros(sub.size, dtype=bool)
    cand = np.nonzero(stable[1:] & stable[:-1] & (sp[1:] == sp[:-1]))[0] + 1
    if cand.size:
        rb = _batch_rho(task, user, scalars, arr, sp[cand], left[cand])
        cont[cand[rb < 1.0 - 1e-6]] = True
    starts = np.nonzero(stable & ~cont)[0]
    # run end: last index j >= start with stable and (j == start or cont[j])
    nxt = np.ones(sub.size, dtype=bool)
    nxt[:-1] = ~cont[1:]
    ends_all = np.nonzero(stable & nxt)[0]
    ends = ends_all[np.searchsorted(ends_all, starts)]
    return sp[starts], left[starts], right[ends]


def stable_kd_intervals_batch(task, user, *, chunk=512, **params):
    """Stable ``k_d`` sets at many parameter points, batched in numpy.

    The batched D-decomposition of :func:`stable_kd_intervals`: one batched
    pencil eigenvalue problem for the crossing frequencies of all points,
    batched Newton polishing, the affine rank-one structure checked at every
    point, and batched eigenvalue confirmations (each candidate piece at its
    midpoint, each finite boundary ``b`` at ``b -/+ tolerance/2``).  A
    point that fails a check is redone with :func:`stable_kd_intervals`.

    When every point of a chunk has the same open-loop matrix and a
    rank-one term that is a positive multiple ``beta_i`` of the first
    point's (a force or error-scale sweep on the path, checked to 1e-10,
    :func:`_family_factor`), point ``i``'s closed loop at gain ``g`` is the
    first point's at ``beta_i g``: the crossing frequencies and the
    stability of each sub-interval between crossings are computed once,
    and only each point's own boundaries are confirmed by eigenvalues.

    Parameters
    ----------
    task, user : str
        As for :func:`stable_kd_intervals`.
    chunk : int, optional
        Points per batched numpy call (an integer >= 1; bounds the memory).
    **params
        Keywords of :func:`symbolic.closed_loop` except ``k_d``; ``c``,
        ``c_tau``, ``force``, ``human_gain``, ``error_scale`` may be arrays
        (broadcast together), timing keywords are scalars.  Defaults from
        :func:`models.params.paper_design`.

    Returns
    -------
    StableKdBatch

    Examples
    --------
    >>> import numpy as np
    >>> b = stable_kd_intervals_batch("path", "perfect", force=np.array([1.0, 2.0]))
    >>> [[round(hi, 6) for lo, hi in p] for p in b.intervals]
    [[0.321785], [0.191743]]
    """
    from models._checks import check_int

    chunk = check_int(chunk, "chunk", 1)
    shape, flat, scalars = _batch_arrays(task, user, params)
    B = int(np.prod(shape)) if shape else 1
    from .coupled import is_coupled

    if is_coupled(task, user):  # no rank-one pencil: each point's m x m set
        return _coupled_batch(task, user, shape, flat, scalars, B)
    out = [None] * B
    cert = np.ones(B, dtype=bool)
    redone = np.zeros(B, dtype=bool)
    kd_s = np.array([0.0, 0.5, 0.2, 0.75])
    g_s = _g_from_kd(kd_s)
    n_fallback = 0
    for start in range(0, B, chunk):
        stop = min(start + chunk, B)
        b = stop - start
        arr = {k: a[start:stop] for k, a in flat.items()}
        pa = _plant(task, user, scalars, k_d=kd_s,
                    **{k: a[:, None] for k, a in arr.items()})
        A = np.broadcast_to(pa.A, (b,) + pa.A.shape[-3:])
        A0, u, v, aerr, rerr = _affine_rank_one(A, g_s)
        bad = ~((aerr < _STRUCTURE_RTOL) & (rerr < _STRUCTURE_RTOL))
        beta = _family_factor(A0, u, v)
        if beta is not None:
            # Every point's closed loop is A0 + (g beta_i) M_0: the first
            # point's at the gain g beta_i.  Its D-decomposition and the
            # stability of each sub-interval between consecutive crossings
            # (constant there) serve the chunk; the pieces scale by 1/beta_i
            # in g.  Each point's own boundaries are still confirmed below.
            idx0, _, gam0, _ = _circle_crossings(A0[:1], u[:1], v[:1])
            kd0 = _kd_from_g(np.where(np.isfinite(gam0) & (gam0 > 0), gam0, 0.0))
            sel0 = (kd0 > 0) & (kd0 < 1)
            p1, lo1, hi1 = _batch_pieces(task, user, scalars,
                                         {k: a[:1] for k, a in arr.items()}, 1,
                                         idx0[sel0], kd0[sel0])
            del p1
            pp = np.repeat(np.arange(b), lo1.size)
            plo = _kd_from_g(_g_from_kd(lo1)[None, :] / beta[:, None]).reshape(-1)
            phi = _kd_from_g(_g_from_kd(hi1)[None, :] / beta[:, None]).reshape(-1)
        else:
            idx, _, gam, _ = _circle_crossings(A0, u, v)
            kd_c = _kd_from_g(np.where(np.isfinite(gam) & (gam > 0), gam, 0.0))
            sel = (kd_c > 0) & (kd_c < 1)
            pp, plo, phi = _batch_pieces(task, user, scalars, arr, b, idx[sel],
                                         kd_c[sel])
        # boundary confirmation: rho < 1 just inside, > 1 just outside
        h = 0.5 * _TOL
        lo_chk = plo > 0.0
        hi_chk = phi < 1.0
        c_pt = np.concatenate([pp[lo_chk], pp[lo_chk], pp[hi_chk], pp[hi_chk]])
        c_kd = np.concatenate([plo[lo_chk] + h, plo[lo_chk] - h,
                               phi[hi_chk] - h, phi[hi_chk] + h])
        c_in = np.concatenate([np.ones(lo_chk.sum(), bool), np.zeros(lo_chk.sum(), bool),
                               np.ones(hi_chk.sum(), bool), np.zeros(hi_chk.sum(), bool)])
        rc = _batch_rho(task, user, scalars, arr, c_pt, c_kd)
        wrong = np.where(c_in, rc >= 1.0, rc <= 1.0)
        failed = bad.copy()
        failed[c_pt[wrong]] = True
        groups = [[] for _ in range(b)]
        for p, lo, hi in zip(pp.tolist(), plo.tolist(), phi.tolist()):
            groups[p].append((lo, hi))
        for p in range(b):
            if failed[p]:
                n_fallback += 1
                kw = dict(scalars)
                kw.update({k: float(a[p]) for k, a in arr.items()})
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", StabilityWarning)
                    one = stable_kd_intervals(task, user, **kw)
                out[start + p] = one.intervals
                cert[start + p] = bool(one.certified)
                redone[start + p] = True
            else:
                out[start + p] = tuple(groups[p])
    res = np.empty(B, dtype=object)
    for i in range(B):
        res[i] = out[i]
    # k_d = 0 belongs to the first piece where the loop is stable there
    closed0 = np.zeros(B, dtype=bool)
    starts0 = np.array([bool(out[i]) and out[i][0][0] == 0.0 for i in range(B)])
    for start in range(0, B, chunk):
        sel = np.nonzero(starts0[start:start + chunk])[0] + start
        if sel.size:
            pts = sel - start
            arr = {k: a[start:start + chunk] for k, a in flat.items()}
            closed0[sel] = _batch_rho(task, user, scalars, arr, pts,
                                      np.zeros(sel.size)) < 1.0
    return StableKdBatch(shape=tuple(shape), intervals=res.reshape(shape),
                         method="d-decomposition", tolerance=_TOL,
                         n_fallback=n_fallback, closed_at_zero=closed0.reshape(shape),
                         certified=cert.reshape(shape), fallback=redone.reshape(shape))


def _coupled_batch(task, user, shape, flat, scalars, B):
    """:func:`stable_kd_intervals_batch` of a coupled fixture: every point by
    :func:`analysis.coupled.coupled_kd_intervals` (the ``m x m`` loop has no
    rank-one pencil to batch); ``method`` names the per-point methods."""
    out = np.empty(B, dtype=object)
    cert = np.zeros(B, dtype=bool)
    closed0 = np.zeros(B, dtype=bool)
    methods = set()
    for p in range(B):
        kw = dict(scalars)
        kw.update({k: float(a[p]) for k, a in flat.items()})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)
            one = stable_kd_intervals(task, user, **kw)
        out[p] = one.intervals
        cert[p] = bool(one.certified)
        closed0[p] = bool(one.intervals and one.intervals[0][0] == 0.0 and one.closed
                          and one.closed[0][0])
        methods.add(one.method)
    return StableKdBatch(shape=tuple(shape), intervals=out.reshape(shape),
                         method="per point, m x m loop (analysis.coupled): "
                         + ", ".join(sorted(methods)),
                         tolerance=_TOL, n_fallback=B, closed_at_zero=closed0.reshape(shape),
                         certified=cert.reshape(shape),
                         fallback=np.ones(B, dtype=bool).reshape(shape))


def _kd_bisection_baseline(task, user, *, tolerance=_TOL, k_start=1e-3, **params):
    """Baseline for benchmarks: bisection on per-point python-control poles.

    For each parameter point, the upper end of the stable piece containing
    ``k_start`` by bisection to ``tolerance`` in ``k_d``, each step building
    :func:`symbolic.closed_loop` and calling ``.poles()``.  Finds one
    boundary per point (it cannot see other pieces).

    Returns
    -------
    ndarray
        Upper ends (nan where ``k_start`` is unstable, 1.0 where stable up
        to ``1 - tolerance``), of the broadcast shape.
    """
    import symbolic

    shape, flat, scalars = _batch_arrays(task, user, params)
    B = int(np.prod(shape)) if shape else 1
    out = np.empty(B)

    def stable(kw, k):
        return np.max(np.abs(symbolic.closed_loop(task, user, k_d=k, **kw).poles())) < 1.0

    for p in range(B):
        kw = dict(scalars)
        kw.update({k: float(a[p]) for k, a in flat.items()})
        if not stable(kw, k_start):
            out[p] = np.nan
            continue
        lo, hi = k_start, 1.0 - tolerance
        if stable(kw, hi):
            out[p] = 1.0
            continue
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            if stable(kw, mid):
                lo = mid
            else:
                hi = mid
        out[p] = 0.5 * (lo + hi)
    return out.reshape(shape)
