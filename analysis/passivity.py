r"""Passivity of the fixture as felt at the operator's hand (issue 13).

The port
--------
The robot with the fixture active, seen from the hand, is a discrete-time
port from the hand force ``f[k]`` (sampled by the force sensor at servo tick
``k``; N, or N m on the cone) to the hand velocity ``y[k]`` applied over
tick ``k`` (m/s, or rad/s): ``y[k] = (e[k+1] - e[k]) / T`` along the
fixture's error direction (``direction="normal"``), or the velocity along
``D`` (``direction="preferred"``).  The fixture loop is closed inside the
port; the operator's own corrective force (``K_h``) and arm are removed: the
operator is the termination.  Built from the tick model of
:mod:`symbolic.plants` (same coefficients, lambdified from the sympy
derivation): per tick

.. math::

    v[k] = \beta_e e[k] + \kappa_m(i) \beta_m s\, e_{held} + \kappa_h \beta_h f[k],
    \qquad e[k+1] = e[k] + T v[k - d],\qquad y[k] = v[k - d],

with ``beta_h = c c_tau`` (where the human's and the arm's force enter),
``kappa`` the cone's rotation factors (section 6 of symbolic/DERIVATION.md;
1 on the path) and ``e_held = e[(j - L) N]`` the camera's sample held over
frame ``j``.  With a camera frame of ``N > 1`` ticks the port is periodic; it
is lifted to the frame rate (``N`` inputs, ``N`` outputs), whose passivity
is the periodic port's.  Along ``D`` the linearisation at zero error has no
fixture feedback: ``y = c f`` delayed by ``d`` ticks (``v = c f`` on the
fixture's preferred direction, eq. 8 with ``D_g = D`` at ``u = 0``).

The criterion
-------------
Discrete-time form of the Colgate-Hogan coupled-stability theorem (Colgate
and Hogan, "Robust control of dynamically interacting systems", Int. J.
Control 48(1), 1988; the sampled-data setting of Colgate and Schenkel,
"Passivity of a class of sampled-data systems: application to haptic
interfaces", J. Robotic Systems 14(1), 1997): the port is coupled-stable
with every passive operator iff it is positive real, i.e. stable with
``He Y(e^{j theta}) = (Y + Y^H)/2 >= 0`` for all ``theta``.  Operators with
at least a damping ``b``, ``Z_h = b + Z_p`` (``Z_p`` passive), are covered
iff the port with the damper attached, ``Y_b = Y (I + b Y)^{-1}``, is
positive real: stable, and ``He Y + b Y^H Y >= 0`` on the unit circle
(``Re Y + b |Y|^2 >= 0`` for one input).  Both conditions are checked; the
circle condition alone (``b >= max -Re(1/Y)``, the ``damping_margin``) is
not enough: for an admittance a damper large enough for it can itself
destabilise the port (``Y = c z^-1``: ``b > 1/c``).

Assumptions: the operator is a linear time-invariant impedance at the servo
rate, positive real from the hand-velocity sequence ``y`` to the force
sequence ``f`` (as a passively discretised continuous impedance is, e.g.
backward-Euler mass-spring-damper chains); the robot is the linearised
model (zero error, nominal force); the lifted port's operator is the
lifted operator (``b I`` for a damper).

A port with no feedthrough (any servo delay ``d >= 1``) is never positive
real for any operator damping: the mean of ``tr He Y_b`` over the unit
circle is ``tr He Y_b(infinity) = 0``, so ``He Y_b >= 0`` would force
``He Y_b = 0``.  The result says so (``certified_damping = None``, with this
reason), and ``kd_max`` is None.

A coupled fixture (a turning error frame: the ``m`` components couple)
has an ``m x m`` port, force vector to velocity vector along its error
frame (:func:`hand_port`); the criterion is the same with matrices: stable,
and ``He Y(e^{j theta}) = (Y + Y^H)/2`` positive semidefinite on the unit
circle (its least eigenvalue ``>= 0``; the multiport form of the
Colgate-Hogan theorem, the passivity theorem for ``m``-ports), and with an
operator damping ``b`` on every component (``b I``) the least eigenvalue of
``He Y + b Y^H Y`` (the damping margin: the smallest such ``b``, the
deficit of the least eigenvalue in damping units).  The exact test of
:mod:`analysis.kyp` is written for ``N x N`` ports and applies unchanged.

Numerics: the circle condition is decided by the exact unit-circle
crossings of the Popov function (the symplectic pencil of
:mod:`analysis.kyp`, with the port's DC zero deflated), the damping margin
bracketed by the same test (proved at the upper end), and ``kd_max`` by
bisection on it; the ``n_freq`` frequency grid is a cross-check (a grid
point that fails is itself a counterexample).  Where the pencil is singular
the grid decides and ``method`` and ``proof`` say so.

Modules
-------
The port itself (:class:`HandPort`, :func:`hand_port`, :func:`port_response`)
is built in :mod:`analysis.port`; this module holds the criterion
(:func:`passivity`, :class:`Passivity`) and re-exports the port's names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._passive_grid import (  # noqa: F401  (the sampled grid: cross-check, fallback)
    LAMBDA_TOL, _circle_ok, _damping_margin, _lam, _margin_curve, _refined_max)
from .port import HandPort, _io_radius, hand_port, port_response  # noqa: F401

__all__ = ["HandPort", "Passivity", "hand_port", "passivity", "port_response"]


_REFERENCES = (
    "Colgate J.E., Hogan N., Robust control of dynamically interacting "
    "systems, Int. J. Control 48(1):65-88, 1988 (coupled stability iff "
    "positive real); Colgate J.E., Schenkel G.G., Passivity of a class of "
    "sampled-data systems: application to haptic interfaces, J. Robotic "
    "Systems 14(1):37-47, 1997")


@dataclass(frozen=True)
class Passivity:
    """Passivity of the hand port (see the module docstring).

    Attributes
    ----------
    passive : bool
        Positive real (stable, ``He Y >= 0`` at every sampled frequency):
        coupled-stable with every passive operator.
    certified : bool
        Positive real with the stated ``operator_damping`` attached (True
        when ``passive``).
    operator_damping : float
        The damping every operator is assumed to have (``b``).
    damping_margin : float or None
        The smallest ``b`` with ``He Y + b Y^H Y >= 0`` on the frequency
        grid (bisection; ``max -lambda_min(He Y^{-1})`` = ``max -Re(1/Y)``
        for one input): the operator damping the circle condition needs
        beyond what the port has (<= 0 when ``He Y >= 0``); None when the
        port does not move (``Y = 0``).
    certified_damping : float or None
        Smallest damping found (circle condition and the stability of
        ``Y_b``) that certifies every operator with at least that damping;
        None when none does (``reason`` says why).
    damper_stable : bool
        ``Y_b`` at ``b = max(damping_margin, operator_damping)`` is stable.
    spectral_radius : float
        Of the port's own ``A`` (the fixture loop with the hand free),
        without hidden modes on the unit circle (the hand position when
        ``k_d = 0``).
    controller_scan : dict or None
        With ``scan_controller``: ``force_filter_hz``, ``virtual_mass`` and
        ``velocity_bandwidth_hz``, each ``{"grid": [...], "certified": [...],
        "min"/"max": ...}`` (the other elements at the design's values);
        ``force_filter_hz.min`` is the smallest certified cut-off on the
        grid, ``virtual_mass.max`` the largest certified mass,
        ``velocity_bandwidth_hz.min`` the smallest certified bandwidth (each
        grid value decided exactly; the set between grid values is not, and
        need not be an interval: the lists show it); ``bounds``: the
        boundary next to that value, bisected with the exact test,
        ``(certified, failing)`` to 1e-6 relative (None at a grid end).
    kd_max : float or None
        Largest ``k_d`` for which ``certified`` holds (grid and bisection),
        None if none.
    rendered_damping, rendered_stiffness : float
        Low-frequency fit ``Z(j w) ~ B + K/(j w)`` of ``Z = 1/H_0`` at
        ``fit_frequency`` (units in ``units``); inf when ``Y = 0``.
    frequency : ndarray
        rad/s (the tick-rate grid up to the Nyquist frequency ``pi/T``).
    response : ndarray (complex)
        ``H_0`` at ``frequency``.
    passivity_index : ndarray
        ``lambda_min (He Y + b Y^H Y)(e^{j theta})`` on the lifted grid ``theta =
        frequency * dt``, wrapped to ``[0, pi]``.
    criterion : dict
        ``name``, ``reference``, ``assumptions``.
    proof, reason : str
    method : str
        What decided the criterion: ``"symplectic pencil"`` (exact
        unit-circle crossings of the Popov function, :mod:`analysis.kyp`,
        for the design, its damping margin and every ``k_d`` of the
        ``kd_max`` search), the no-feedthrough identity, or a sampled grid
        where the pencil was singular (then nothing sampled is claimed
        proved; ``proof`` says which part).
    damping_margin_bounds : (float, float) or None
        ``(lo, hi)``: the circle condition is proved at ``hi`` (=
        ``damping_margin``) and fails at a computed frequency for every
        ``b < lo``; None when the margin is sampled.
    kd_max_bounds : (float, float or None) or None
        ``(kd_max, hi)``: the criterion is proved at ``kd_max`` and fails at
        ``hi`` (None: ``kd_max`` is the top of the grid).
    witness_frequency : float or None
        A frequency (rad/s; 0 = the limit at DC) at which ``He Y_b`` has a
        negative eigenvalue at the design (None when the circle condition
        holds).
    kyp : dict or None
        With ``lmi=True``: the KYP LMI's damping margin
        (:func:`analysis.kyp.kyp_damping_margin`), a cross-check.
    """

    task: str
    user: str
    direction: str
    passive: bool
    certified: bool
    operator_damping: float
    damping_margin: float | None
    certified_damping: float | None
    damper_stable: bool
    spectral_radius: float
    kd_max: float | None
    rendered_damping: float
    rendered_stiffness: float
    fit_frequency: float
    frequency: np.ndarray
    response: np.ndarray
    passivity_index: np.ndarray
    lifted_theta: np.ndarray
    ticks: int
    units: dict
    criterion: dict
    proof: str
    reason: str
    parameters: dict
    controller_scan: dict | None = None
    method: str = ""
    damping_margin_bounds: tuple | None = None
    kd_max_bounds: tuple | None = None
    witness_frequency: float | None = None
    kyp: dict | None = None

    def to_dict(self):
        """JSON-ready dict (arrays as lists; complex as ``[re, im]``)."""
        out = {k: getattr(self, k) for k in (
            "task", "user", "direction", "passive", "certified",
            "operator_damping", "damping_margin", "certified_damping",
            "damper_stable", "spectral_radius", "kd_max", "rendered_damping",
            "rendered_stiffness", "fit_frequency", "ticks", "units", "controller_scan",
            "criterion", "proof", "reason", "parameters", "method",
            "damping_margin_bounds", "kd_max_bounds", "witness_frequency", "kyp")}
        out["frequency_response"] = {
            "frequency": self.frequency.tolist(),
            "real": self.response.real.tolist(),
            "imag": self.response.imag.tolist(),
            "lifted_theta": self.lifted_theta.tolist(),
            "passivity_index": self.passivity_index.tolist(),
        }
        return out


def _circle_proved(port, b, theta, grid=True):
    """The circle condition at ``b``: ``(holds, proved, witness, lam)``.

    Decided by the exact crossings of :func:`analysis.kyp.circle_test`
    (``proved``); with ``grid`` also on the sampled grid (a cross-check: a
    grid point below the tolerance is itself a witness).  ``witness`` is a
    lifted angle where the condition fails (None when it holds).  When the
    pencil is singular the grid decides and ``proved`` is False."""
    from . import kyp

    ct = kyp.circle_test(port.A, port.B, port.C, port.D, b)
    lam = None
    if grid or ct is None:
        g_holds, lam = _circle_ok(port, b, theta)
    if ct is None:
        wit = None if g_holds else float(theta[int(np.argmin(lam))])
        return g_holds, False, wit, lam, True
    agrees = (not grid) or ct.holds == g_holds or not ct.holds  # a grid may miss a dip
    if grid and ct.holds and not g_holds:  # the grid found what the pencil missed
        return False, True, float(theta[int(np.argmin(lam))]), lam, False
    return ct.holds, True, ct.witness, lam, agrees


def _check_port(port, b, theta, margin=True, grid=True):
    """The criterion at damping ``b``: a dict with ``certified`` (``Y_b``
    stable and the circle condition), ``proved`` (decided by the pencil),
    ``witness`` (lifted angle where the circle condition fails), ``lam``
    (the grid's ``lambda_min``, or zeros), and with ``margin``:
    ``damping_margin``, ``bounds`` (``lo, hi``: proved at ``hi``, failing
    at every ``b < lo``), ``margin_proved``, ``damper_stable``."""
    zero = not (np.any(port.D) or (np.any(port.B) and np.any(port.C)))
    rho = _io_radius(port.A, port.B, port.C)
    if zero:  # no motion: no power exchanged, stable whatever the operator
        return dict(certified=rho < 1.0, proved=True, witness=None,
                    lam=np.zeros(theta.shape), grid_agrees=True,
                    damping_margin=None, bounds=None,
                    margin_proved=True, damper_stable=True)
    holds, proved, wit, lam, agrees = _circle_proved(port, b, theta, grid=grid)
    if lam is None:
        lam = np.zeros(theta.shape)
    ok = holds and _io_radius(*port.with_damper(b)[:3]) < 1.0
    out = dict(certified=bool(ok), proved=proved, witness=wit, lam=lam,
               grid_agrees=agrees)
    if not margin:
        return out
    from . import kyp

    dm = kyp.damping_margin(port.A, port.B, port.C, port.D)
    if dm is not None:
        m, bounds, mp = float(dm[1]), (float(dm[0]), float(dm[1])), True
    else:  # undecided (a singular pencil): sampled
        m, bounds, mp = float(_damping_margin(port, theta)), None, False
    bb = max(b, m) if np.isfinite(m) else b
    out.update(damping_margin=m, bounds=bounds, margin_proved=mp,
               damper_stable=bool(_io_radius(*port.with_damper(bb)[:3]) < 1.0))
    return out


def _strictly_causal(port):
    return bool(np.all(np.diag(port.D) == 0.0))


def _certified_damping(port, margin, theta):
    """Smallest damping found, at ``max(margin, 0)`` or on a geometric scan
    above it, with ``Y_b`` stable and the circle condition holding (checked
    directly at that damping), or None."""
    if margin is None:
        return 0.0
    if not np.isfinite(margin) or _strictly_causal(port):
        return None
    b0 = max(margin, 0.0)
    for b in np.concatenate([[b0], (b0 * (1 + 1e-9) + 1e-12) * np.geomspace(1.0, 1e4, 41)]):
        if _io_radius(*port.with_damper(b)[:3]) < 1.0 and \
                _circle_proved(port, b, theta)[0]:
            return float(b)
    return None


def passivity(task, user, *, direction="normal", operator_damping=0.0,
              n_freq=1025, kd_grid=40, scan_controller=False, lmi=False, **design):
    """Is the fixture coupled-stable with every passive operator?

    Parameters
    ----------
    task, user : str
        As for :func:`symbolic.plant_arrays`.
    direction : {"normal", "preferred"}
    operator_damping : float, optional
        ``b >= 0`` (N s/m; N m s/rad on the cone): certify operators with
        at least this damping (default 0: every passive operator).
    n_freq : int, optional
        Frequencies of the circle check (16 to 100 000).
    kd_grid : int, optional
        ``k_d`` grid of the ``kd_max`` search on ``[0, 0.999]`` (2 to 1000;
        bisection refines the last certified point).
    scan_controller : bool, optional
        Also scan ``force_filter_hz`` (0.1-1000 Hz, 25 values, log),
        ``virtual_mass`` (0.01-100 kg or kg m^2, 25 values, log) and
        ``velocity_bandwidth_hz`` (0.1-1000 Hz) for the criterion (see
        ``controller_scan``).
    lmi : bool, optional
        Also solve the KYP LMI for the damping margin
        (:func:`analysis.kyp.kyp_damping_margin`, cvxpy; a cross-check of
        the pencil's number, in ``kyp``).
    **design
        The model keywords (:func:`hand_port`); missing ones take
        :func:`models.params.paper_design`.

    Returns
    -------
    Passivity
    """
    from models.params import paper_design

    b = float(operator_damping)
    if not (b >= 0.0 and math.isfinite(b)):
        raise ValueError(f"operator_damping={operator_damping!r} must be finite "
                         f"and >= 0 (N s/m; N m s/rad on the cone)")
    if not (isinstance(n_freq, (int, np.integer)) and 16 <= n_freq <= 100_000):
        raise ValueError(f"n_freq={n_freq!r} must be an integer in [16, 100000]")
    if not (isinstance(kd_grid, (int, np.integer)) and 2 <= kd_grid <= 1000):
        raise ValueError(f"kd_grid={kd_grid!r} must be an integer in [2, 1000]")
    kw = paper_design(task, user) if task in ("rcm", "path") and user in (
        "perfect", "human") else {}
    kw.update(design)
    port = hand_port(task, user, direction=direction, **kw)
    theta = math.pi * (np.arange(n_freq) + 0.5) / n_freq  # open (0, pi)
    chk = _check_port(port, b, theta)
    ok, margin, damper_stable, lam = (chk["certified"], chk["damping_margin"],
                                      chk["damper_stable"], chk["lam"])
    rho = _io_radius(port.A, port.B, port.C)
    passive = _check_port(port, 0.0, theta, margin=False)["certified"] if b > 0 else ok
    cert_b = _certified_damping(port, margin, theta)
    if margin is None:
        reason = "the port does not move (Y = 0: c_tau = 0): no power is exchanged"
    elif _strictly_causal(port):
        reason = ("the port has no feedthrough (servo delay: "
                  f"{round(float(kw.get('servo_delay', 0.0)) / port.servo_period)} tick(s)): "
                  "not positive real for any operator damping (the mean of tr He Y_b "
                  "over the unit circle is tr He Y_b(inf) = 0)")
    elif rho >= 1.0:
        reason = f"the port is unstable with the hand free (spectral radius {rho:.6g})"
    elif ok:
        reason = "positive real" + (f" with the operator damping {b:g}" if b else "")
    else:
        reason = ("the port with the damper is unstable"
                  if chk["witness"] is None else
                  f"He Y + b Y^H Y < 0 at {chk['witness'] / port.dt:.6g} rad/s "
                  f"(damping margin {margin:.6g})")
    # kd_max: the criterion decided by the pencil at every k_d tried
    kd_max = kd_bounds = None
    kd_proved = True
    if not (direction == "preferred" or margin is None or _strictly_causal(port)):
        def holds(kd):
            kk = dict(kw, k_d=float(kd))
            r = _check_port(hand_port(task, user, direction=direction, **kk),
                            b, theta, margin=False, grid=False)
            return r["certified"], r["proved"]
        grid = np.linspace(0.0, 0.999, kd_grid)
        res = [holds(x) for x in grid]
        flags = [f for f, _ in res]
        kd_proved = all(p for _, p in res)
        if any(flags):
            i = max(j for j, f in enumerate(flags) if f)
            lo = grid[i]
            hi = None
            if i + 1 < len(grid):
                hi = grid[i + 1]
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    f, p = holds(mid)
                    kd_proved = kd_proved and p
                    lo, hi = (mid, hi) if f else (lo, mid)
                    if hi - lo <= 1e-9:
                        break
            # the grid cross-check at the reported value
            kk = dict(kw, k_d=float(lo))
            last = _check_port(hand_port(task, user, direction=direction, **kk),
                               b, theta, margin=False)
            if last["certified"]:
                kd_max = float(lo)
                kd_bounds = (float(lo), None if hi is None else float(hi))
            kd_proved = kd_proved and last["proved"]
    elif direction == "preferred" and ok:
        kd_max = 0.999  # k_d does not enter the preferred port
        kd_bounds = (0.999, None)
    # rendered impedance at a low frequency
    T = port.servo_period
    w_fit = 1e-3 / (T * port.ticks)
    H = port_response(port, np.array([w_fit]))[0]
    if port.channels > 1:  # the least over the channels: lambda_min of He Z, He(j w Z)
        if not np.any(H):
            Br = Kr = math.inf
        else:
            Z = np.linalg.inv(H)
            Br = float(np.linalg.eigvalsh(0.5 * (Z + Z.conj().T))[0])
            jZ = 1j * w_fit * Z
            Kr = float(np.linalg.eigvalsh(0.5 * (jZ + jZ.conj().T))[0])
    elif H == 0:
        Br = Kr = math.inf
    else:
        Z = 1.0 / H
        Br, Kr = float(Z.real), float(-w_fit * Z.imag)
    freq = np.linspace(0.0, math.pi / T, n_freq)[1:]
    resp = port_response(port, freq)
    lifted = np.abs(np.angle(np.exp(1j * freq * port.dt)))
    idx = np.clip(np.round(lifted / math.pi * n_freq - 0.5).astype(int), 0, n_freq - 1)
    criterion = dict(
        name="positive realness of the hand port (discrete-time Colgate-Hogan "
             "coupled stability); with operator damping b: Y (I + b Y)^-1 "
             "positive real",
        reference=_REFERENCES,
        assumptions=(
            "operator: LTI, positive real at the servo rate from the hand "
            "velocity over each tick to the sampled force (a passively "
            "discretised continuous impedance); robot: the linearised model at "
            "zero error and nominal force; lifted port (camera frame of N "
            "ticks) with the lifted operator"
            + ("" if port.channels == 1 else
               f"; a coupled fixture's {port.channels} x {port.channels} port along its "
               "error frame (the hand force and velocity vectors): He Y >= 0 as a "
               "matrix (least eigenvalue), the operator an m-port, damping b on every "
               "component; rendered damping and stiffness the least eigenvalues of "
               "He Z and He(j w Z), Z = H_0^-1")))
    if margin is not None and _strictly_causal(port):
        method = ("no feedthrough: proved not positive real for any damping "
                  "(mean-value identity); damping margin: "
                  + ("symplectic pencil" if chk["margin_proved"] else "sampled"))
    elif chk["proved"] and chk["margin_proved"] and kd_proved:
        method = "symplectic pencil"
    else:
        method = "sampled grid where the pencil was singular (see proof)"
    dmb = chk["bounds"]
    proof = (
        "stability: eigenvalues; circle condition: exact unit-circle crossings "
        "of the Popov function (eigenvalues of the symplectic pencil, "
        "analysis.kyp; DC zero of the port deflated), sign checked between "
        "crossings, tolerance lambda_min >= -1e-10 scale"
        + ("" if chk["proved"] else " -- the pencil was singular at this design: "
           f"the circle condition is SAMPLED at {n_freq} frequencies")
        + (f"; damping margin in [{dmb[0]:.10g}, {dmb[1]:.10g}] (proved at the "
           "upper end, a failing frequency below the lower)" if dmb else
           "; damping margin: sampled (singular pencil)")
        + ("; kd_max: the criterion proved at kd_max and failing at the upper "
           f"end of kd_max_bounds, decided at the {kd_grid} grid k_d values and "
           "the bisection points only (not proved between grid points below)"
           if kd_max is not None and direction == "normal" else "")
        + (f"; cross-check: the grid of {n_freq} frequencies agrees" if chk["grid_agrees"]
           else f"; the grid of {n_freq} frequencies found a failing frequency "
           "that the pencil did not: NOT certified")
        + "; no-feedthrough ports: proved non-certifiable (mean-value identity)")
    kyp_out = None
    if lmi and margin is not None:
        from .kyp import kyp_damping_margin

        kyp_out = kyp_damping_margin(port.A, port.B, port.C, port.D)
    witness = chk["witness"]
    params = dict(kw)
    return Passivity(
        task=task, user=user, direction=direction, passive=bool(passive),
        certified=bool(ok), operator_damping=b, damping_margin=margin,
        certified_damping=cert_b, damper_stable=bool(damper_stable),
        spectral_radius=rho, kd_max=kd_max, rendered_damping=Br,
        rendered_stiffness=Kr, fit_frequency=float(w_fit), frequency=freq,
        response=resp, passivity_index=lam[idx], lifted_theta=lifted,
        controller_scan=(_controller_scan(task, user, direction, b, theta, kw)
                         if scan_controller else None),
        ticks=port.ticks, units=port.units, criterion=criterion, proof=proof,
        reason=reason, parameters=params, method=method,
        damping_margin_bounds=dmb, kd_max_bounds=kd_bounds,
        witness_frequency=None if witness is None else float(witness / port.dt),
        kyp=kyp_out)


def _controller_scan(task, user, direction, b, theta, kw):
    """Criterion over log grids of the force filter, the virtual mass and
    the velocity-loop bandwidth."""
    out = {}
    for name, grid, pick in (("force_filter_hz", np.geomspace(0.1, 1000.0, 25), "min"),
                             ("virtual_mass", np.geomspace(0.01, 100.0, 25), "max"),
                             ("velocity_bandwidth_hz", np.geomspace(0.1, 1000.0, 25), "min")):
        flags = []
        for v in grid:
            try:
                port = hand_port(task, user, direction=direction, **dict(kw, **{name: float(v)}))
            except ValueError:  # e.g. the cone's velocity loop along D: refused
                flags.append(False)
                continue
            flags.append(_check_port(port, b, theta, margin=False)["certified"])
        ok = [float(v) for v, f in zip(grid, flags) if f]
        best = (min(ok) if pick == "min" else max(ok)) if ok else None
        out[name] = {"grid": grid.tolist(), "certified": [bool(f) for f in flags],
                     pick: best, "bounds": _scan_bounds(
                         task, user, direction, b, theta, kw, name, grid, flags, pick)}
    return out


def _scan_bounds(task, user, direction, b, theta, kw, name, grid, flags, pick):
    """Bisect (on log) between the extreme certified grid value and its
    failing neighbour: ``(certified end, failing end)`` to 1e-6 relative,
    each decided by the exact test; None when there is no such neighbour."""
    idx = [i for i, f in enumerate(flags) if f]
    if not idx:
        return None
    i = min(idx) if pick == "min" else max(idx)
    j = i - 1 if pick == "min" else i + 1
    if not 0 <= j < len(grid):
        return None
    good, bad = math.log(grid[i]), math.log(grid[j])

    def holds(v):
        try:
            port = hand_port(task, user, direction=direction, **dict(kw, **{name: v}))
        except ValueError:
            return False
        return _check_port(port, b, theta, margin=False, grid=False)["certified"]

    while abs(good - bad) > 1e-6:
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if holds(math.exp(mid)) else (good, mid)
    return (math.exp(good), math.exp(bad))
