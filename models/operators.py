r"""Operators coupled to the robot in the simulator: time-varying arms and
linear passive impedances (issue 13, "Validate both").

The operator's force along the error direction ``n`` is written, at servo
tick ``k``, as

.. math::

    f_{op}[k] = -\big(z_0[k]\, y[k] + s[k]\big),

with ``y[k] = (e[k+1] - e[k]) / T`` the hand velocity over tick ``k``
(the robot's applied velocity along ``n``), ``z_0`` the operator's
feedthrough (N s/m) and ``s`` the part fixed by its past and by the
current error ``e[k]``.  Two timings:

``timing="tick"`` (paper-compatible; the default of the simulator's and the
linear model's arm, :class:`models.users.HumanModel`, DERIVATION.md
section 7)
    ``f_a[k] = -(M (e[k] - 2e[k-1] + e[k-2])/T^2 + B (e[k] - e[k-1])/T +
    K e[k])``: backward differences of the error *before* tick ``k``, i.e.
    ``-(M (y[k-1] - y[k-2])/T + B y[k-1] + K e[k])``: seen from the hand
    port the backward-Euler impedance one tick late (``z_0 = 0``).  This is
    the arm the linear model and the box certificates
    (:func:`analysis.stable_kd_intervals` with ranges) cover.

``timing="servo"`` (the operator acts on the current tick's motion)
    ``f_a[k] = -(M (y[k] - y[k-1])/T + B y[k] + K e[k+1])`` with ``e[k+1] =
    e[k] + T y[k]``: the backward-Euler impedance ``Z(z) = M (1 - z^{-1})/T
    + B + K T / (1 - z^{-1})``, positive real for ``M, B, K >= 0`` (the map
    ``s = (1 - z^{-1})/T`` takes ``|z| >= 1`` into ``Re s >= 0``).  This is
    the class of the passivity certificate (:func:`analysis.passivity`: an
    LTI operator, positive real at the servo rate from ``y`` to ``f``).
    When the servo delay is zero ``y[k]`` depends on ``f[k]`` and the
    simulator solves for it each tick (:mod:`models.simulate.core`).

Classes
-------
:class:`ArmSchedule`
    Mass, damping and stiffness given per tick (piecewise-constant
    switching, drift, jumps), either timing.
:class:`Impedance`
    An LTI impedance in state space (servo timing),
    ``f = C x + D y + K (e + T y)``, ``x[k+1] = A x[k] + B y[k]``:
    ``Z(z) = D + C (zI - A)^{-1} B + K T z / (z - 1)``.  Built from
    mass/spring/damper branches (:meth:`Impedance.from_branches`) or as the
    Cayley transform of a bounded-real system
    (:meth:`Impedance.cayley`: ``Z = R (1 + G)/(1 - G)``, positive real
    and biproper when ``G`` is stable with ``|G| < 1`` on the circle).

Both take a batch axis (one operator per simulated member).  The path task
only (the cone's lever arm is not wired here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ArmSchedule", "Impedance", "OPERATOR_TIMINGS", "BRANCH_KINDS"]

#: The two timings of an arm (module docstring).
OPERATOR_TIMINGS = ("tick", "servo")

#: Branch kinds of :meth:`Impedance.from_branches` (continuous impedance,
#: discretised by backward Euler ``s = (1 - z^{-1})/T``):
#: ``"mass"`` ``m s``; ``"damper"`` ``b``; ``"spring"`` ``k/s`` (on the
#: error: the hand's equilibrium is the reference); ``"maxwell"`` a spring
#: ``k`` in series with a damper ``b``, ``k b/(b s + k)``; ``"inerter"`` a
#: mass ``m`` in series with a damper ``b``, ``m b s/(m s + b)``.
BRANCH_KINDS = ("mass", "damper", "spring", "maxwell", "inerter")


def _nonneg_array(value, name, unit):
    a = np.asarray(value, dtype=float)
    if a.dtype == object or not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and >= 0 ({unit}); got "
                         f"min {np.nanmin(a) if a.size else 'empty'}")
    return a


@dataclass(frozen=True)
class ArmSchedule:
    """An operator's arm whose impedance changes tick by tick.

    Parameters
    ----------
    mass, damping, stiffness : array_like
        kg, N s/m, N/m; shape ``(n,)`` (every member) or ``(n, B)`` (one
        column per member); entry ``k`` is used at servo tick ``k``, the
        last entry after ``n`` ticks.  Scalars are a constant arm.
    timing : {"tick", "servo"}
        ``"tick"``: the simulator's and linear model's arm (backward
        differences of the error before the tick; the default of
        :class:`models.users.HumanModel`); ``"servo"``: on the current
        tick's motion (positive real at the servo rate).  See the module
        docstring.

    Examples
    --------
    >>> ArmSchedule([0.5, 1.0], 6.45, 135.0).ticks
    2
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    timing: str = "tick"

    def __post_init__(self):
        if self.timing not in OPERATOR_TIMINGS:
            raise ValueError(f"timing={self.timing!r} is not one of {OPERATOR_TIMINGS}")
        arrs = []
        for name, unit in (("mass", "kg"), ("damping", "N s/m"), ("stiffness", "N/m")):
            a = _nonneg_array(getattr(self, name), name, unit)
            if a.ndim == 0:
                a = a.reshape(1)
            if a.ndim not in (1, 2) or a.shape[0] < 1:
                raise ValueError(f"{name} must have shape (n,) or (n, B) with n >= 1 "
                                 f"(got {a.shape})")
            arrs.append(a)
        n = max(a.shape[0] for a in arrs)
        for name, a in zip(("mass", "damping", "stiffness"), arrs):
            if a.shape[0] not in (1, n):
                raise ValueError(f"{name} has {a.shape[0]} ticks, the schedule {n} "
                                 f"(allowed: 1 or {n})")
        widths = {a.shape[1] for a in arrs if a.ndim == 2} - {1}
        if len(widths) > 1:
            raise ValueError(f"mass, damping and stiffness have different member "
                             f"counts {sorted(widths)}")
        for name, a in zip(("mass", "damping", "stiffness"), arrs):
            a = np.array(a, dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def ticks(self):
        """Length ``n`` of the schedule (ticks)."""
        return max(self.mass.shape[0], self.damping.shape[0], self.stiffness.shape[0])

    @property
    def members(self):
        """Member count of the schedule (1 when it is shared)."""
        w = [a.shape[1] for a in (self.mass, self.damping, self.stiffness) if a.ndim == 2]
        return max(w) if w else 1

    def _runtime(self, B, T, e0):
        return _ArmRuntime(self, B, T)


class _ArmRuntime:
    """Per-run state of an :class:`ArmSchedule` (private to the simulator)."""

    def __init__(self, sched, B, T):
        if sched.members not in (1, B):
            raise ValueError(f"operator has {sched.members} members, the simulation "
                             f"{B} (allowed: 1 or {B})")
        self.s = sched
        self.B = B
        self.T = T
        self.servo = sched.timing == "servo"
        self.e_hist = None
        self.y1 = np.zeros(B)

    def _at(self, a, k):
        row = a[min(k, a.shape[0] - 1)]
        return np.broadcast_to(row, (self.B,))

    def free(self, k, e):
        """``(z0, s)`` at tick ``k`` for the true error ``e`` (B,)."""
        M = self._at(self.s.mass, k)
        Bd = self._at(self.s.damping, k)
        K = self._at(self.s.stiffness, k)
        T = self.T
        if not self.servo:
            if self.e_hist is None:
                self.e_hist = (e.copy(), e.copy())
            e1, e2 = self.e_hist
            # the expression of models.simulate.core's HumanModel arm, term
            # for term (bitwise the same force for a constant schedule)
            s = M * (e - 2.0 * e1 + e2) / (T * T) + Bd * (e - e1) / T + K * e
            return None, s
        z0 = M / T + Bd + K * T
        s = -(M * self.y1) / T + K * e
        return z0, s

    def commit(self, k, y, e):
        """Record the hand velocity ``y`` applied over tick ``k``."""
        if self.servo:
            self.y1 = y.copy()
        else:
            e1 = self.e_hist[0]
            self.e_hist = (e.copy(), e1)


def _circle_response(a, b, c, d):
    """``G(e^{j theta}) = c (e^{j theta} I - a)^{-1} b + d`` of a scalar state
    space ``(n, n), (n,), (n,), scalar`` at the 4096 frequencies
    ``theta = pi (k + 1/2) / 4096`` (:meth:`Impedance.cayley`'s check), complex
    ``(4096,)``: the 4096 solves of ``(z I - a) x = b`` in one batched call
    (the same LAPACK solve per frequency, so the same ``x``), then ``c @ x``
    row by row; ``d`` everywhere when ``n = 0``."""
    z = np.exp(1j * (np.pi * (np.arange(4096) + 0.5) / 4096))
    n = a.shape[0]
    if not n:
        return np.full(z.shape, d, complex)
    X = np.linalg.solve(z[:, None, None] * np.eye(n) - a,
                        np.broadcast_to(b[:, None], (z.size, n, 1)))[..., 0]
    return d + np.array([c @ x for x in X])


@dataclass(frozen=True)
class Impedance:
    """A linear time-invariant impedance at the servo rate (servo timing).

    ``f[k] = C x[k] + D y[k] + K (e[k] + T y[k])`` (the force the operator
    resists with, N), ``x[k+1] = A x[k] + B y[k]``, ``x[0] = 0``, ``y`` the
    hand velocity over tick ``k`` (m/s) and ``e`` the error (the spring's
    equilibrium is the reference).  Transfer function from ``y`` to ``f``:
    ``Z(z) = D + C (zI - A)^{-1} B + K T z/(z - 1)``.

    Parameters
    ----------
    A, B, C, D, K : array_like
        Shapes ``(..., n, n)``, ``(..., n)``, ``(..., n)``, ``(...)``,
        ``(...)``; a leading member axis of length ``M`` (or none: one
        operator).  ``n = 0`` is allowed (a static operator).
    servo_period : float
        ``T`` (s) the impedance is sampled at; the simulation's must match.

    Examples
    --------
    >>> z = Impedance.from_branches([("damper", 10.0)], 1 / 300)
    >>> float(z.response([0.3])[0, 0].real)
    10.0
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    K: np.ndarray
    servo_period: float

    def __post_init__(self):
        A = np.asarray(self.A, dtype=float)
        if A.ndim == 2:
            A = A[None]
        if A.ndim != 3 or A.shape[1] != A.shape[2]:
            raise ValueError(f"A must have shape (n, n) or (M, n, n) (got {A.shape})")
        M, n = A.shape[0], A.shape[1]

        def vec(x, name):
            x = np.asarray(x, dtype=float)
            if x.ndim == 1:
                x = x[None]
            x = np.broadcast_to(x, (M, n)) if x.shape[0] == 1 else x
            if x.shape != (M, n):
                raise ValueError(f"{name} must have shape ({n},) or ({M}, {n}) "
                                 f"(got {x.shape})")
            return np.array(x)

        def sca(x, name):
            x = np.asarray(x, dtype=float).reshape(-1)
            x = np.broadcast_to(x, (M,)) if x.size == 1 else x
            if x.shape != (M,):
                raise ValueError(f"{name} must be a scalar or have {M} entries (got "
                                 f"{x.shape})")
            return np.array(x)

        B, C = vec(self.B, "B"), vec(self.C, "C")
        D, K = sca(self.D, "D"), sca(self.K, "K")
        for name, x in (("A", A), ("B", B), ("C", C), ("D", D), ("K", K)):
            if not np.all(np.isfinite(x)):
                raise ValueError(f"{name} must be finite")
        if np.any(K < 0):
            raise ValueError(f"K={K.min():g} must be >= 0 (N/m)")
        if np.any(D + K * float(self.servo_period) < 0):
            raise ValueError("the feedthrough D + K T must be >= 0 (a positive-real "
                             "impedance has Re Z(inf) >= 0)")
        T = float(self.servo_period)
        if not (math.isfinite(T) and T > 0):
            raise ValueError(f"servo_period={self.servo_period!r} must be > 0 (s)")
        if n and np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
            raise ValueError("A must be Schur stable (|eig| < 1): the springs go in K")
        for name, x in (("A", A), ("B", B), ("C", C), ("D", D), ("K", K)):
            x.setflags(write=False)
            object.__setattr__(self, name, x)
        object.__setattr__(self, "servo_period", T)

    timing = "servo"

    @property
    def members(self):
        """Number of operators (the member axis)."""
        return self.A.shape[0]

    @property
    def order(self):
        """States ``n`` (the spring's position is the error, no state)."""
        return self.A.shape[1]

    def feedthrough(self):
        """``Z(inf) = D + K T`` per operator (N s/m)."""
        return self.D + self.K * self.servo_period

    def response(self, theta):
        """``Z(e^{j theta})``, shape ``(M, len(theta))``."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        z = np.exp(1j * theta)
        out = self.D[:, None] + self.K[:, None] * self.servo_period * z / (z - 1.0)
        n = self.order
        if n:
            zI = z[None, :, None, None] * np.eye(n)
            X = np.linalg.solve(zI - self.A[:, None], np.broadcast_to(
                self.B[:, None, :, None], (self.members, z.size, n, 1)))[..., 0]
            out = out + np.einsum("mi,mti->mt", self.C, X)
        return out

    def with_damping(self, b):
        """The operators with a damper ``b >= 0`` (N s/m) in parallel
        (``Z + b``)."""
        b = float(b)
        if not (b >= 0 and math.isfinite(b)):
            raise ValueError(f"b={b!r} must be finite and >= 0 (N s/m)")
        return Impedance(self.A, self.B, self.C, self.D + b, self.K, self.servo_period)

    def select(self, idx):
        """The operators at ``idx`` (an :class:`Impedance`)."""
        idx = np.atleast_1d(idx)
        return Impedance(self.A[idx], self.B[idx], self.C[idx], self.D[idx],
                         self.K[idx], self.servo_period)

    # ---------------------------------------------------------------- makers
    @classmethod
    def from_branches(cls, branches, servo_period):
        """Parallel mass/spring/damper branches, backward Euler.

        Parameters
        ----------
        branches : sequence of (kind, value)
            ``kind`` in :data:`BRANCH_KINDS`; ``value`` ``m`` (kg), ``b``
            (N s/m), ``k`` (N/m), ``(k, b)`` (maxwell) or ``(m, b)``
            (inerter), all > 0.
        servo_period : float
            ``T`` (s).

        Returns
        -------
        Impedance
            One operator.  ``mass``: ``m (1 - z^{-1})/T`` (state
            ``y[k-1]``); ``maxwell``: the branch force ``g``,
            ``g[k] = (k T b y[k] + b g[k-1])/(b + k T)``; ``inerter`` the
            same with ``(m, b)``: ``g[k] = m b (y[k] - y[k-1])/(m + b T)
            + m g[k-1]/(m + b T)``.
        """
        T = float(servo_period)
        Dsum, Ksum = 0.0, 0.0
        blocks = []
        for item in branches:
            try:
                kind, val = item
            except (TypeError, ValueError) as exc:
                raise ValueError(f"branch {item!r} must be (kind, value)") from exc
            if kind not in BRANCH_KINDS:
                raise ValueError(f"branch kind {kind!r} is not one of {BRANCH_KINDS}")
            vals = np.atleast_1d(np.asarray(val, dtype=float))
            want = 2 if kind in ("maxwell", "inerter") else 1
            if vals.size != want or not np.all(np.isfinite(vals)) or np.any(vals <= 0):
                raise ValueError(f"branch {kind!r} value {val!r} must be {want} "
                                 f"finite number(s) > 0")
            if kind == "damper":
                Dsum += vals[0]
            elif kind == "spring":
                Ksum += vals[0]
            elif kind == "mass":  # (m/T)(y - x), x[k+1] = y[k]
                m = vals[0]
                blocks.append((np.array([[0.0]]), np.array([1.0]), np.array([-m / T]),
                               m / T))
            elif kind == "maxwell":  # g = (kTb y + b g1)/(b + kT)
                k, b = vals
                q = b + k * T
                blocks.append((np.array([[b / q]]), np.array([k * T * b / q]),
                               np.array([b / q]), k * T * b / q))
            else:  # inerter (m, b): g = (m b (y - y1) + m g1)/(m + b T)
                m, b = vals
                q = m + b * T
                # states (g[k-1], y[k-1]); g[k] = (m/q) g1 - (m b/q) y1 + (m b/q) y
                A = np.array([[m / q, -m * b / q], [0.0, 0.0]])
                blocks.append((A, np.array([m * b / q, 1.0]),
                               np.array([m / q, -m * b / q]), m * b / q))
        n = sum(b[0].shape[0] for b in blocks)
        A = np.zeros((n, n))
        Bv, Cv = np.zeros(n), np.zeros(n)
        i = 0
        for a, bb, cc, dd in blocks:
            j = i + a.shape[0]
            A[i:j, i:j], Bv[i:j], Cv[i:j] = a, bb, cc
            Dsum += dd
            i = j
        return cls(A, Bv, Cv, Dsum, Ksum, T)

    @classmethod
    def cayley(cls, a, b, c, d, level, servo_period):
        """``Z = R (1 + G)(1 - G)^{-1}`` of a bounded-real ``G``.

        Parameters
        ----------
        a, b, c, d : array_like
            ``G``'s state space, ``(n, n)``, ``(n,)``, ``(n,)``, scalar;
            ``G`` must be stable with ``|G(e^{j theta})| < 1`` (checked on
            4096 frequencies with a 1e-9 allowance; the caller keeps a
            margin).
        level : float
            ``R > 0`` (N s/m).
        servo_period : float

        Returns
        -------
        Impedance
            Positive real (``Re Z = R (1 - |G|^2)/|1 - G|^2 > 0``), biproper
            (``Z(inf) = R (1 + d)/(1 - d) > 0``), no spring.
        """
        a = np.atleast_2d(np.asarray(a, dtype=float))
        b = np.asarray(b, dtype=float).reshape(-1)
        c = np.asarray(c, dtype=float).reshape(-1)
        d = float(d)
        R = float(level)
        if not (R > 0 and math.isfinite(R)):
            raise ValueError(f"level={level!r} must be > 0 (N s/m)")
        n = a.shape[0]
        G = _circle_response(a, b, c, d)
        if (n and np.max(np.abs(np.linalg.eigvals(a))) >= 1.0) or \
                np.max(np.abs(G)) >= 1.0 - 1e-9 or abs(d) >= 1.0:
            raise ValueError("G must be stable with |G| < 1 on the unit circle")
        s = 1.0 / (1.0 - d)
        A = a + np.outer(b, c) * s
        Bv = b * s
        Cv = 2.0 * R * s * c
        D = R * (2.0 * s - 1.0)
        return cls(A, Bv, Cv, D, 0.0, servo_period)

    @classmethod
    def stack(cls, operators):
        """One :class:`Impedance` of several (states padded with zeros)."""
        ops = list(operators)
        if not ops:
            raise ValueError("operators is empty")
        T = ops[0].servo_period
        if any(o.servo_period != T for o in ops):
            raise ValueError("operators have different servo periods")
        n = max(o.order for o in ops)
        M = sum(o.members for o in ops)
        A = np.zeros((M, n, n))
        Bm, Cm = np.zeros((M, n)), np.zeros((M, n))
        D, K = np.zeros(M), np.zeros(M)
        i = 0
        for o in ops:
            j = i + o.members
            q = o.order
            A[i:j, :q, :q], Bm[i:j, :q], Cm[i:j, :q] = o.A, o.B, o.C
            D[i:j], K[i:j] = o.D, o.K
            i = j
        return cls(A, Bm, Cm, D, K, T)

    def _runtime(self, B, T, e0):
        if abs(T - self.servo_period) > 1e-12 * T:
            raise ValueError(f"operator servo_period={self.servo_period:g} s differs "
                             f"from the simulation's {T:g} s")
        return _ImpedanceRuntime(self, B)


class _ImpedanceRuntime:
    """Per-run state of an :class:`Impedance` (private to the simulator)."""

    def __init__(self, z, B):
        M = z.members
        if M not in (1, B):
            raise ValueError(f"operator has {M} members, the simulation {B} "
                             f"(allowed: 1 or {B})")
        def full(x):
            return np.broadcast_to(x, (B,) + x.shape[1:])
        self.A, self.Bv, self.C = full(z.A), full(z.B), full(z.C)
        self.D, self.K = full(z.D), full(z.K)
        self.T = z.servo_period
        self.x = np.zeros((B, z.order))
        self.z0 = self.D + self.K * self.T

    def free(self, k, e):
        s = np.einsum("bi,bi->b", self.C, self.x) + self.K * e
        return self.z0, s

    def commit(self, k, y, e):
        if self.x.shape[1]:
            self.x = np.einsum("bij,bj->bi", self.A, self.x) + self.Bv * y[:, None]
