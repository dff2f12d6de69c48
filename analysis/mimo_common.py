r"""Common-perturbation phase and delay margins of ``m x m`` loops (issue 14).

The loop-at-a-time margins of :func:`analysis.mimo.mimo_margins` perturb one
channel with the others closed.  A phase lag that acts on every channel at
once (an actuator or filter lag common to all axes) can destabilise the loop
at a smaller angle: on the helix tube (perfect user, default design) the
loop-at-a-time phase margin is 80.77 deg, but every channel rotated by
``e^{-j theta}`` together goes unstable at ``theta = 67.36`` deg
(:func:`common_phase_margin`; the audit of issue 14).

Common phase margin
-------------------
With unit negative feedback the closed loop is ``P = A - G``, ``G = B C``.
Every channel rotated by ``zeta = e^{-j theta}`` gives ``A_theta = A - zeta
G`` (complex), and the common phase margin is the smallest ``|theta|`` at
which ``A_theta`` has a root on the unit circle (``A`` is real, so ``theta``
and ``-theta`` are crossings together).  A root ``z`` on the circle of a
matrix ``M`` is a root ``1/z = conj(z)`` of ``conj(M)``, so ``M \otimes
conj(M) - I`` is singular (Stephanos' theorem, as in
:func:`analysis.loops.family_gain_intervals`).  With ``zeta = 1 + r`` and
``conj(zeta) = 1/zeta`` on the circle (``conj(r) = -r/(1 + r)``),

.. math::

    (P - r G) \otimes (P - \bar r G) - I
      = K_0 - r\, G \otimes P - \bar r\, P \otimes G + r \bar r\, G \otimes G,
    \qquad K_0 = P \otimes P - I,

and with ``G \otimes P = (B \otimes I)(C \otimes P)``, ``P \otimes G = (I
\otimes B)(P \otimes C)``, ``G \otimes G = (B \otimes B)(C \otimes C)``
Sylvester's determinant identity reduces it to ``det(I + D(r) H) = 0``,
``H = V K_0^{-1} U`` of size ``q = 2 n m + m^2``, ``D(r) = diag(-r, r/(1 + r),
-r^2/(1 + r))``; times ``1 + r`` this is the quadratic eigenvalue problem

.. math::

    \big(I + r (I + E_1 H) + r^2 E_2 H\big) x = 0, \qquad
    E_1 = diag(-I, I, 0), \; E_2 = diag(-I, 0, -I),

linearised in ``s = 1/r`` (size ``2 q``).  ``K_0`` is invertible because
``P`` is stable (separation ``1 - rho(P)^2``); it is applied by Stein
solves with one Schur form (:func:`analysis.rankm._stein_solve`).  Every
crossing ``theta`` is among the candidates ``zeta = 1 + r`` with ``|zeta| =
1`` (a superset: products ``lambda_i conj(lambda_j) = 1`` of two roots off
the circle are candidates too, harmless).  The candidates cut ``[0, pi]``
into sub-intervals, each decided by the eigenvalues of ``A_theta`` at its
middle; the first unstable one's end is located by brentq on the spectral
radius.  Certified unless a Stein residual exceeds 1e-8, a middle is within
rounding of radius 1, or the located end is not on its sides of radius 1.

Common delay margin (error frame)
---------------------------------
At each crossing ``(theta, w)`` (``e^{j w}`` the root on the circle of
``A_theta``; with ``(-theta, -w)``) a delay ``tau`` common to every channel
of the loop as it is written (``e^{-j w tau}``) reaches it when ``w tau =
theta mod 2 pi``: the common delay margin is the smallest such ``tau >
0``.  This is the delay of the loop in its own (error) frame; a fixture
whose frame turns also turns the corrections during a real delay, which
:func:`analysis.coupled._delay_ticks_check` checks on the fixture's model.

What it does not cover
----------------------
Independent simultaneous perturbations of the channels (a different phase
on each) can destabilise at a smaller angle than both the loop-at-a-time
and the common margin; only the multiloop disk margin
(:func:`analysis.mimo.disk_margin`, a guaranteed ``2 atan(alpha/2)`` phase
for every such perturbation) covers them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["CommonMargins", "NOT_SIMULTANEOUS", "common_phase_margin"]

#: What loop-at-a-time margins do not cover (said in every MimoMargins).
NOT_SIMULTANEOUS = (
    "the loop-at-a-time figures are not margins for perturbations of every channel at "
    "once: a rotation common to every channel (common) can destabilise at a smaller "
    "angle, and only the multiloop disk margin covers independent simultaneous "
    "perturbations")

#: Relative distance of ``|zeta|`` from 1 below which a candidate is kept
#: (ill-conditioned near double crossings; extra candidates are harmless).
_CIRCLE_RTOL = 1e-3

#: Largest relative Stein residual for a certified result.
_STEIN_RTOL = 1e-8


@dataclass(frozen=True)
class CommonMargins:
    """Margins of a square loop for a perturbation common to every channel.

    Attributes
    ----------
    phase_margin_deg : float or None
        Smallest ``|theta|`` (deg) at which ``A - e^{-j theta} B C`` has a
        root on the unit circle (inf: none in ``[0, 180]``; None: the loop
        is unstable).
    frequency : float
        Frequency of that root (rad/s; nan if none).
    delay_margin_s : float or None
        Smallest delay common to every channel, in the loop's own frame,
        that reaches a crossing (s; inf if none).
    crossings : tuple of (float, float)
        Every crossing ``(theta_deg, w_rad_s)`` found in ``theta`` in
        ``(-180, 180]``, ``w`` in ``(-pi, pi] / dt``.
    certified : bool
    note : str
    checks : dict
        ``stein_residual``, ``separation``, ``size`` (of the eigenvalue
        problem), ``candidates``, the radius either side of the end.
    """

    phase_margin_deg: float | None
    frequency: float
    delay_margin_s: float | None
    crossings: tuple
    certified: bool
    note: str
    dt: float
    checks: dict = field(default_factory=dict, compare=False)

    def to_dict(self):
        """JSON-ready dict; inf and nan become None."""
        from .margins import _json_ready

        return _json_ready(dict(phase_margin_deg=self.phase_margin_deg,
                                frequency=self.frequency,
                                delay_margin_s=self.delay_margin_s,
                                crossings=[list(c) for c in self.crossings],
                                certified=self.certified, note=self.note, dt=self.dt,
                                checks=dict(self.checks)))


def _candidates(P, B, C):
    """``zeta`` of the reduced quadratic problem (module docstring) and the
    Stein residual."""
    from scipy.linalg import schur

    from .rankm import _stein_solve

    n, m = B.shape
    T, Z = schur(P.astype(complex), output="complex")
    nm, mm = n * m, m * m
    # right-hand sides: block 1 (a, i): b_a e_i^T; block 3 (a, b): b_a b_b^T;
    # block 2 (i, a): e_i b_a^T = block 1's transpose (P real: S(Y^T) = S(Y)^T)
    Ys = np.zeros((nm + mm, n, n))
    for a in range(m):
        for i in range(n):
            Ys[a * n + i, :, i] = B[:, a]
        for b in range(m):
            Ys[nm + a * m + b] = np.outer(B[:, a], B[:, b])
    X = _stein_solve(T, Z, Ys)
    res = P @ X @ P.T - X - Ys
    rel = float(np.max(np.abs(res)) / max(float(np.max(np.abs(Ys))), 1e-300))
    CXPt = C @ X @ P.T            # (k, m, n): V1 applied, index c*n + j
    PXCt = P @ X @ C.T            # (k, n, m): V2, index j*m + c
    CXCt = C @ X @ C.T            # (k, m, m): V3, index c*m + d

    def rows(v1, v2, v3):
        return np.concatenate([v1.reshape(v1.shape[0], -1), v2.reshape(v2.shape[0], -1),
                               v3.reshape(v3.shape[0], -1)], axis=1)
    s1, s3 = slice(0, nm), slice(nm, nm + mm)
    col1 = rows(CXPt[s1], PXCt[s1], CXCt[s1])                       # block-1 columns
    # block 2 column (i, a) is X^T of block 1's (a, i): C X^T P^T = (P X C^T)^T, ...
    order = np.arange(nm).reshape(m, n).T.reshape(-1)               # i*m + a -> a*n + i
    col2 = rows(np.transpose(PXCt[s1], (0, 2, 1))[order],
                np.transpose(CXPt[s1], (0, 2, 1))[order],
                np.transpose(CXCt[s1], (0, 2, 1))[order])
    col3 = rows(CXPt[s3], PXCt[s3], CXCt[s3])
    H = np.concatenate([col1, col2, col3], axis=0).T                # (q, q)
    q = H.shape[0]
    e1 = np.concatenate([-np.ones(nm), np.ones(nm), np.zeros(mm)])
    e2 = np.concatenate([-np.ones(nm), np.zeros(nm), -np.ones(mm)])
    Q1 = np.eye(q) + e1[:, None] * H
    Q2 = e2[:, None] * H
    # s^2 I + s Q1 + Q2 = 0 (s = 1/r): companion of size 2q
    Mc = np.zeros((2 * q, 2 * q), dtype=H.dtype)
    Mc[:q, q:] = np.eye(q)
    Mc[q:, :q] = -Q2
    Mc[q:, q:] = -Q1
    s = np.linalg.eigvals(Mc)
    s = s[np.abs(s) > 1e-300]
    zeta = 1.0 + 1.0 / s
    return zeta, rel, 2 * q


def _polish(t, eig):
    """A candidate ``theta`` moved onto the crossing beside it: brentq on the
    modulus of the root nearest the circle, in windows growing from 1e-9
    (relative) to 1e-3; unchanged where no window brackets a sign change (a
    tangency, or a spurious candidate)."""
    from scipy.optimize import brentq

    def f(x):
        ev = eig(x)
        return float(np.abs(ev[np.argmin(np.abs(np.abs(ev) - 1.0))]) - 1.0)
    ft = f(t)
    if ft == 0.0:
        return t
    for d in (1e-9, 1e-7, 1e-5, 1e-3):
        h = d * max(1.0, t)
        for a, b in ((t - h, t), (t, t + h)):
            a, b = max(a, 0.0), min(b, math.pi)
            if b > a and f(a) * f(b) < 0.0:
                return float(brentq(f, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps,
                                    maxiter=200))
    return t


def _merge(c, tol=1e-8):
    """Candidates closer than ``tol`` (rad) merged into one."""
    out = []
    for x in c:
        if out and x - out[-1] <= tol * max(1.0, x):
            continue
        out.append(x)
    return out


def common_phase_margin(L):
    """Common-perturbation phase and delay margins of a square loop (module
    docstring).

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction or tuple
        Square, strictly proper, discrete-time loop ``(A, B, C, D[, dt])``
        (unit negative feedback).

    Returns
    -------
    CommonMargins

    Examples
    --------
    Two integrators coupled by a rotation, ``L = g R(phi) / (z - 1)``: the
    closed-loop roots ``1 - g e^{+-j phi}`` reach the circle when every
    channel is rotated by ``acos(g/2) - phi``.

    >>> g, phi = 0.05, 0.5
    >>> R = g * np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    >>> cm = common_phase_margin((np.eye(2), R, np.eye(2), np.zeros((2, 2))))
    >>> round(cm.phase_margin_deg, 9) == round(math.degrees(math.acos(g / 2) - phi), 9)
    True
    """
    from scipy.optimize import brentq

    from .mimo import _as_mimo

    A, B, C, _, dt = _as_mimo(L)
    G = B @ C
    P = A - G
    n = A.shape[0]

    def eig(theta):
        return np.linalg.eigvals(A - np.exp(-1j * theta) * G)

    def rho(theta):
        return float(np.max(np.abs(eig(theta)))) if n else 0.0

    rho0 = rho(0.0)
    if not rho0 < 1.0:
        return CommonMargins(None, math.nan, None, (), False,
                             f"UNSTABLE (spectral radius {rho0:.6g}): no margins", dt)
    if n == 0 or not np.any(G):
        return CommonMargins(math.inf, math.nan, math.inf, (), True,
                             "no loop gain: no crossing", dt)
    lam = np.linalg.eigvals(P)
    sep = float(np.min(np.abs(np.multiply.outer(lam, lam) - 1.0)))
    zeta, stein, size = _candidates(P, B, C)
    on = np.abs(np.abs(zeta) - 1.0) <= _CIRCLE_RTOL
    cands = [_polish(float(t), eig) for t in np.sort(np.abs(np.angle(zeta[on])))
             if 0.0 < t <= math.pi]
    cands = _merge(sorted(cands))
    notes = []
    ok = stein <= _STEIN_RTOL
    if not ok:
        notes.append(f"a Stein residual {stein:.2g} > {_STEIN_RTOL:g}")
    # sub-intervals between candidates, each decided at its middle
    edges = [0.0] + cands + [math.pi]
    pm, w_c, prev = math.inf, math.nan, 0.0
    spread = 64 * np.finfo(float).eps * max(1.0, float(np.abs(A).max() + np.abs(G).max()))
    for a, b in zip(edges[:-1], edges[1:]):
        if b - a <= 0.0:
            continue
        mid = 0.5 * (a + b)
        r = rho(mid)
        if abs(r - 1.0) <= 10 * spread:
            ok = False
            notes.append(f"radius {r:.12g} within rounding of 1 at theta = "
                         f"{math.degrees(mid):.6g} deg")
        if r >= 1.0:
            lo_t = prev
            f = lambda t: rho(t) - 1.0  # noqa: E731
            pm_r = brentq(f, lo_t, mid, xtol=1e-14, rtol=4 * np.finfo(float).eps,
                          maxiter=200)
            pm = math.degrees(pm_r)
            h = 1e-9 * max(pm_r, 1e-6)
            r_in, r_out = rho(pm_r - h), rho(pm_r + h)
            if not (r_in < 1.0 < r_out) and not (abs(r_in - 1.0) <= 10 * spread):
                ok = False
                notes.append(f"the end {pm:.9g} deg is not between radius < 1 and > 1 "
                             f"(radius {r_in:.12g}, {r_out:.12g})")
            ev = eig(pm_r)
            w_c = abs(float(np.angle(ev[np.argmin(np.abs(np.abs(ev) - 1.0))]))) / dt
            break
        prev = mid
    # every crossing (theta, w) for the delay: the candidates where A_theta has a
    # root on the circle, and their mirror images
    crossings, dm = [], math.inf
    for t in cands:
        for sgn in (1.0, -1.0):
            ev = eig(sgn * t)
            for z in ev[np.abs(np.abs(ev) - 1.0) <= 1e-7]:
                w = float(np.angle(z))
                crossings.append((math.degrees(sgn * t), w / dt))
                if w > 1e-12:
                    dm = min(dm, float(np.mod(sgn * t, 2 * math.pi)) / w * dt)
    crossings = tuple(sorted(set((round(a, 9), round(b, 9)) for a, b in crossings)))
    note = ("common perturbation: every channel rotated by the same e^{-j theta} "
            "(exact crossings from the Kronecker condition reduced by the loop's rank, "
            "each sub-interval decided by eigenvalues); independent perturbations of "
            "the channels are covered only by the multiloop disk margin")
    if not ok:
        note = "NOT certified (" + "; ".join(notes) + "): " + note
    return CommonMargins(pm, w_c, dm, crossings, bool(ok), note, dt,
                         dict(stein_residual=stein, separation=sep, size=size,
                              candidates=len(cands), spectral_radius=rho0))
