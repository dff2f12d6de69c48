"""Result objects of the stable sets: :class:`StableSet`, :class:`Crossing`.

A stable set is the union of open (or, at an admissible range end, closed)
pieces, with the method that found it, its tolerance and whether it is
certified; :class:`StabilityWarning` flags a set that is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["StabilityWarning", "Crossing", "StableSet", "format_end"]


def format_end(x, spec, side):
    """An end of a stable piece printed with ``format(x, spec)``, rounded inward.

    Rounded to nearest, a printed upper end can lie above the proved one
    (0.19174263269895883 as ``.10g`` reads 0.1917426327): the printout would
    claim more than is proved.  Here an upper end is rounded down and a
    lower end up, to the digits ``spec`` shows.

    Parameters
    ----------
    x : float
        The end (``inf``, ``-inf`` and ``nan`` print as ``format`` prints
        them).
    spec : str
        A ``format`` spec of the kind ``".9f"`` or ``".10g"``.
    side : {"lo", "hi"}
        Which end: ``"lo"`` printed at or above ``x``, ``"hi"`` at or below.

    Returns
    -------
    str
        The nearest of the numbers ``spec`` can show (``"g"``: with ``x``'s
        own significant digits) on that side of ``x``.

    Examples
    --------
    >>> format_end(0.19174263269895883, ".10g", "hi"), format_end(0.19174263269895883, ".6f", "lo")
    ('0.1917426326', '0.191743')

    Where the nearest rounding carries into the next decade, the unit is
    still ``x``'s last digit: 0.99996 to four digits down is 0.9999, not 0.999.

    >>> format_end(0.99996, ".4g", "hi"), format_end(-0.99996, ".4g", "lo")
    ('0.9999', '-0.9999')
    """
    from decimal import Decimal

    if side not in ("lo", "hi"):
        raise ValueError(f"side={side!r} is not one of ('lo', 'hi')")
    s = format(x, spec)
    if not math.isfinite(x) or (float(s) <= x if side == "hi" else float(s) >= x):
        return s
    if spec.endswith("f"):
        unit = Decimal(1).scaleb(-int(spec[1:-1]))
    else:  # "g": one unit of x's last significant digit shown (its exact exponent)
        unit = Decimal(1).scaleb(Decimal(x).adjusted() - max(int(spec[1:-1]), 1) + 1)
    d = Decimal(s)
    return format(float(d - unit if side == "hi" else d + unit), spec)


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


#: What :meth:`StableSet.describe` adds to "certified" for a certificate
#: whose rounding is not bounded (:attr:`StableSet.rounding`).
_ROUNDING_TEXT = {
    "eigenvalues": "rounding of the floating-point eigenvalues estimated, not bounded",
    "estimated": "rounding allowance estimated from two evaluations, not bounded",
    "computed": ("evaluation rounding bounded for the tick or closed-loop matrices as "
                 "computed; their own float64 construction not covered"),
}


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
    rounding : str
        How the certificate of a :attr:`certified` set treats rounding
        (audit9): ``"bounded"`` (every rounding bounded: the Rouche scan of
        the closed form, the branch and bound's zero exclusion on the closed
        form's coefficients with their error bounds (its one stable member
        is a point inside a vertex's D-decomposition piece, by eigenvalues:
        audit6 found it far from the circle in every case), the
        enumeration's proved per-delay verdicts), ``"eigenvalues"`` (the crossings and the sides of
        the circle from floating-point eigenvalues of the computed matrices:
        the D-decomposition, the Edge Theorem, the gain sets of
        :mod:`analysis.loop_sets` and :mod:`analysis.mimo`; exact for those
        matrices up to the eigenvalue solver's rounding, which is checked
        against margins and estimated, not bounded), ``"computed"`` (the
        tick model's family of :mod:`analysis.robust_ctrl` and the coupled
        fixtures' of :mod:`analysis.coupled_bnb`: every rounding of their
        evaluation bounded, :mod:`analysis.verified_det`, for the tick or
        closed-loop matrices as computed; their own float64 construction
        from the model's parameters not covered; audit13) or
        ``"estimated"`` (the allowance itself estimated from two evaluations
        of the same matrices: no route since audit13; kept for saved
        results).  Only ``"bounded"`` is a proof in exact arithmetic;
        :meth:`describe` and :meth:`to_dict` say which.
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
    rounding: str = "eigenvalues"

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
        def end(x, side=None):  # a piece's end inward (format_end)
            if side is not None:
                return format_end(x, ".10g", side)
            return "inf" if math.isinf(x) else f"{x:.10g}"

        u = f" {unit}" if unit else ""
        parts = []
        for i, (lo, hi) in enumerate(self.intervals):
            c_lo, c_hi = self._ends_closed(i)
            parts.append(f"{'[' if c_lo else '('}{end(lo, 'lo')}, {end(hi, 'hi')}"
                         f"{']' if c_hi else ')'}")
        text = (", ".join(parts) or "none") + u
        if self.period is not None:
            text += f", repeating every {self.period:.10g}{u}"
        elif self.searched is not None:
            text += f" (searched {end(self.searched[0])} to {end(self.searched[1])}{u}" \
                    f"; nothing is claimed above)"
        text += f"; {self.method}, " + ("certified" if self.certified else "NOT certified")
        if self.certified and self.rounding in _ROUNDING_TEXT:
            text += f" ({_ROUNDING_TEXT[self.rounding]})"
        if self.resolution is not None:
            text += f", resolution {self.resolution:.3g}{u}"
        if self.box:
            rng = ", ".join(f"{k} {lo:g}:{hi:g}" for k, (lo, hi) in self.box.items())
            text += f"; for every operator in {rng}"
            for w in self.worst:
                op = ", ".join(f"{k}={v:.6g}" for k, v in w["operator"].items())
                side = w.get("end") if w.get("end") in ("lo", "hi") else None
                text += f"; {end(w['k_d'], side)} set by {op}"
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
            "rounding": self.rounding,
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
