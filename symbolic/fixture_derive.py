r"""The derivation written once for the fixture interface (issue 14).

For any :class:`models.fixtures.Fixture` the error rate is built in sympy
from the law, eqs. (8) and (11), in the 6-D twist/wrench coordinates, as
:mod:`symbolic.derive` does for the paper's two tasks, but from the
fixture's own expressions ``D(x)``, ``u(x)``, ``push(x)`` and error frame
``N(x)``:

* the tool is at the pose ``x(sigma + V tau, e)`` (:meth:`Fixture.pose`:
  the reference at parameter ``sigma`` displaced by the error coordinates
  ``e``; ``V = c F sigma_rate`` the reference's parameter rate under the
  nominal force, ``tau`` the time into the application tick);
* the fixture's held sample was taken ``A_m`` ticks earlier, at
  ``x(sigma - V T A_m, e_m / s)``; ``D``, ``push`` and
  ``u = s u(x_m)`` (error units) are evaluated there;
* the user's force is ``F push(x_m) + N(x_h) f_h`` with ``f_h`` the human's
  corrective force (``m`` components along the error frame of the tick it is
  computed in, ``A_h`` ticks before application);
* the error rate is ``grad E . xdot`` for a fixture with error coordinates
  ``E(p, z)`` in closed form (:attr:`Fixture.error_expr`; ``xdot = (v_lin,
  omega x z)``), and for a curve ``r(sigma)`` the transport of its error
  frame, ``de/dt = N' v_lin + (dN/dsigma' N e) sigma_dot`` with
  ``sigma_dot = r' . v_lin / |r'|^2`` (first order in ``e``: the coupling of
  the error components by the turning frame, e.g. a tube's torsion).

Linearised about the reference, ``de/dt = B_e e + B_m e_m + B_h f_h``
(``m x m`` matrices, :func:`fixture_linearise`); the per-tick factors of the
moving reference (:func:`fixture_rotation_factor`) are the mean of
``B_m(tau)`` over the application tick divided by its static value, by
Gauss-Legendre quadrature of the lambdified derivative: for the paper's cone
it is ``kappa(A)`` of :func:`symbolic.derive.rotating_frame` (tested to
1e-12), for a circle of radius ``R`` the same with ``alpha = c F T / R``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .derive import F, K_h, T, c, c_tau, k_d, s

__all__ = [
    "FixtureLinearisation",
    "check_reference",
    "reference_variation",
    "fixture_rate",
    "fixture_linearise",
    "fixture_rotation_factor",
    "decoupled_coefficients",
    "decoupled_derivation",
    "fixture_tick_matrices",
    "local_sigma_rate",
]

_tau = sp.Symbol("tau", nonnegative=True)
_A_m = sp.Symbol("A_m", nonnegative=True)
_A_h = sp.Symbol("A_h", nonnegative=True)
_sigma = sp.Symbol("sigma", real=True)
_ARGS = (c, c_tau, k_d, F, s, K_h)


def _span_apply(D, w):
    """``[D] w = D (D'D)^-1 D' w`` (eq. 4) for ``D`` of full column rank."""
    if D.shape[1] == 1:
        return D * ((D.T * w)[0, 0] / (D.T * D)[0, 0])
    G = D.T * D
    return D * (G.inv() * (D.T * w))


def _law(f, D, u):
    """Eq. (8) with ``D_g`` of eq. (11); ``f, u`` 6x1, ``D`` 6xq."""
    fnorm = sp.sqrt((f.T * f)[0, 0])
    Dg = (1 - k_d) * _span_apply(D, f) + k_d * fnorm * (u - _span_apply(D, u))
    fg = _span_apply(Dg, f)
    return c * (fg + c_tau * (f - fg))


def _xreplace(expr, rule):
    """``expr.xreplace(rule)`` (a sympy expression or matrix), each distinct
    subexpression replaced once.

    sympy's ``xreplace`` walks an expression as a tree, so a subexpression
    shared by many others is rebuilt as often as it occurs: the moving
    tube's rate (a few thousand distinct nodes) was walked 1.1 million
    times, 40 % of its derivation.  This is ``Basic._xreplace`` node by node
    (a node in ``rule`` is replaced, others are rebuilt from their replaced
    arguments when one changed, ``func(*args)``), with the result of each
    node kept: the same expression, so the same generated code (checked on
    the built-in fixtures' derivations).
    """
    if not rule:
        return expr
    memo = {}

    def rep(e):
        try:
            return memo[e]
        except KeyError:
            pass
        if e in rule:
            out = rule[e], True
        else:
            args, changed = [], False
            for a in e.args:
                if getattr(a, "_xreplace", None) is not None:
                    a, ch = rep(a)
                    changed |= ch
                args.append(a)
            out = (e.func(*args), True) if changed else (e, False)
        memo[e] = out
        return out
    if isinstance(expr, sp.MatrixBase):
        return expr.applyfunc(lambda x: rep(x)[0])
    return rep(expr)[0]


def _subs_pose(expr, fx, pose):
    from models.fixtures.base import P, Z

    p, z, prm = pose
    rep = {P[i]: p[i] for i in range(3)}
    rep.update({Z[i]: z[i] for i in range(3)})
    rep.update(dict(zip(fx.params, prm)))
    return _xreplace(sp.Matrix(expr), rep)


def fixture_rate(fixture, user, *, moving=False, sigma_rate=None):
    """The nonlinear error rate of ``fixture`` (module docstring).

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    moving : bool
        About the moving reference (``tau``, ages ``A_m``, ``A_h``) or with
        sample, command and tool at one place (static).
    sigma_rate : float, optional
        ``d sigma / dt`` per unit speed ``c F`` for ``moving`` (default the
        fixture's :attr:`sigma_rate`; :func:`fixture_tick_matrices` gives a
        curve's local ``1 / |r'(sigma0)|``).

    Returns
    -------
    rate : sympy.Matrix, shape (m, 1)
        ``de/dt`` (m/s or rad/s).
    variables : dict
        ``{"e": [...], "e_m": [...], "f_h": [...]}`` (sympy symbols, ``m``
        each; ``f_h`` empty for the perfect user), and ``tau, A_m, A_h``.
    """
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")
    _check_shapes(fixture)
    m = fixture.m
    ev = sp.Matrix(sp.symbols(f"e0:{m}", real=True))
    emv = sp.Matrix(sp.symbols(f"e_m0:{m}", real=True))
    fhv = sp.Matrix(sp.symbols(f"f_h0:{m}", real=True)) if user == "human" else sp.zeros(m, 1)
    rate_sigma = (fixture.sigma_rate if sigma_rate is None else sigma_rate) \
        if moving else None
    if moving and rate_sigma is None:
        raise ValueError(f"fixture {fixture.name!r}: its reference is not a uniform "
                         "motion (sigma_rate is None); only the static linearisation "
                         "applies")
    V = c * F * rate_sigma if moving else 0
    sig_t = _sigma + V * _tau
    sig_m = _sigma - V * T * _A_m
    sig_h = _sigma - V * T * _A_h
    tool = fixture.pose(sig_t, ev)
    smp = fixture.pose(sig_m, emv / s)
    hum = fixture.pose(sig_h, sp.zeros(m, 1))
    D = _subs_pose(fixture.D_expr, fixture, smp)
    u = s * _subs_pose(fixture.u_expr, fixture, smp)
    push = _subs_pose(fixture.push_expr, fixture, smp)
    Nh = _subs_pose(fixture.N_expr, fixture, hum)
    f = F * push + Nh * fhv
    v = _law(f, D, u)
    p, z, prm = tool
    zt = sp.Matrix(z)
    if getattr(fixture, "error_expr", None) is not None:
        from models.fixtures.base import P, Z

        E = sp.Matrix(fixture.error_expr)
        zdot = sp.Matrix(v[3:, 0]).cross(zt)
        rate = E.jacobian(P) * sp.Matrix(v[:3, 0]) + E.jacobian(Z) * zdot
        rate = _subs_pose(rate, fixture, tool)
    else:  # a curve r(sigma): transport of the error frame
        if len(fixture.params) != 1:
            raise ValueError(f"fixture {fixture.name!r} has {len(fixture.params)} "
                             "parameters and no error_expr")
        prm0 = fixture.params[0]
        r = sp.Matrix(fixture.reference)
        k = r.shape[0]
        N = sp.Matrix(fixture.N_expr)[:k, :]
        r_s = r.diff(prm0)
        vl = sp.Matrix(v[:k, 0])
        sdot = (r_s.T * vl)[0, 0] / (r_s.T * r_s)[0, 0]
        rate = N.T * vl + (N.diff(prm0).T * N) * ev * sdot
        rate = _subs_pose(rate, fixture, tool)
    variables = {"e": list(ev), "e_m": list(emv), "f_h": list(fhv) if user == "human" else [],
                 "tau": _tau, "A_m": _A_m, "A_h": _A_h, "sigma": _sigma}
    return rate, variables


def _check_shapes(fixture):
    """ValueError naming the attribute whose shape does not fit the fixture's
    ``n`` and ``m`` (:class:`models.fixtures.Fixture`: ``D`` 6 x n, ``u`` and
    ``push`` 6, the error frame ``N`` 6 x m, ``error_expr`` m rows)."""
    n, m = int(fixture.n), int(fixture.m)
    want = {"D_expr": (6, n), "u_expr": (6, 1), "push_expr": (6, 1), "N_expr": (6, m)}
    if getattr(fixture, "error_expr", None) is not None:
        want["error_expr"] = (m, 1)
    for key, shape in want.items():
        val = getattr(fixture, key, None)
        if val is None:
            continue
        got = sp.Matrix(val).shape
        if got != shape:
            raise ValueError(f"fixture {fixture.name!r}: {key} has shape {got}; allowed: "
                             f"{shape} (n = {n} preferred directions, m = {m} error "
                             "components)")


@dataclass(frozen=True)
class FixtureLinearisation:
    """``de/dt = B_e e + B_m e_m + B_h f_h`` about a fixture's reference.

    Attributes
    ----------
    fixture, user
    B_e, B_m, B_h : sympy.Matrix, shape (m, m)
        In the symbols ``c, c_tau, k_d, F, s, K_h`` of
        :mod:`symbolic.derive` (``B_h`` zero for the perfect user).
    sigma : float
        The reference parameter it was taken at.
    """

    fixture: object
    user: str
    B_e: sp.Matrix
    B_m: sp.Matrix
    B_h: sp.Matrix
    sigma: float


def fixture_linearise(fixture, user, *, sigma=None):
    """The static linearisation of :func:`fixture_rate` at ``sigma``.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    sigma : float, optional
        Reference parameter (default the fixture's ``sigma0``).

    Returns
    -------
    FixtureLinearisation
        Cached on the instance (the scalar route's decoupling check and the
        ``m x m`` coefficients of :mod:`symbolic.fixture_mimo` share it).
    """
    sig = fixture.sigma0 if sigma is None else float(sigma)
    memo = fixture.__dict__.setdefault("_vfstab_linearisations", {})
    got = memo.get((user, sig))
    if got is None:
        got = memo[(user, sig)] = _linearise(fixture, user, sig)
    return got


def check_reference(fixture, sigma=None):
    """ValueError naming the fixture when its one-parameter reference is not
    a regular point at ``sigma`` (default ``sigma0``): ``r`` or ``r'`` not
    real and finite there (a user's expression undefined at the start, e.g.
    ``sqrt(s - 1)`` or ``1/s`` at ``s = 0``), or ``r' = 0`` (the tangent
    vanishes: the preferred direction ``D(x)`` loses rank there).  Fixtures
    without such a reference pass (their linearisation is checked for
    finite real entries by :func:`decoupled_coefficients`)."""
    if fixture.reference is None or len(fixture.params) != 1:
        return
    sig = fixture.params[0]
    s0 = fixture.sigma0 if sigma is None else float(sigma)
    r = sp.Matrix(fixture.reference)
    for what, expr in (("r(sigma)", r), ("the tangent r'(sigma)", r.diff(sig))):
        try:
            vals = [complex(sp.N(x.xreplace({sig: s0}))) for x in expr]
        except (TypeError, ValueError, ZeroDivisionError):
            vals = [complex("nan")]
        if not all(np.isfinite(v) and v.imag == 0 for v in vals):
            raise ValueError(
                f"fixture {fixture.name!r}: {what} is not real and finite at sigma0 = "
                f"{s0:g} ({[str(x.xreplace({sig: s0})) for x in expr]}); allowed: a "
                "reference defined (real, finite, differentiable) at the point the "
                "loop is linearised at")
        if what != "r(sigma)" and max(abs(v) for v in vals) == 0.0:
            raise ValueError(
                f"fixture {fixture.name!r}: the tangent r'(sigma0 = {s0:g}) is zero: the "
                "preferred direction D(x) loses rank there (a cusp or a stop of the "
                "parametrisation); allowed: a regular point, |r'(sigma0)| > 0 (move "
                "sigma0 or reparametrise)")


def _linearise(fixture, user, sig):
    check_reference(fixture, sig)
    rate, var = fixture_rate(fixture, user)
    rate = _xreplace(rate, {_sigma: sig})
    zero = {x: 0 for x in var["e"] + var["e_m"] + var["f_h"]}
    m = fixture.m

    def jac(vs):
        if not vs:
            return sp.zeros(m, m)
        return _xreplace(rate.jacobian(sp.Matrix(vs)), zero)
    return FixtureLinearisation(fixture, user, jac(var["e"]), jac(var["e_m"]),
                                jac(var["f_h"]), sig)


def decoupled_coefficients(fixture, user, *, sigma=None, rtol=1e-12, samples=4, seed=0):
    """The scalar ``(beta_e, beta_m, beta_h)`` of a fixture whose loop is
    ``m`` decoupled copies (``B = beta I``), as lambdified functions of
    ``(c, c_tau, k_d, force, error_scale, human_gain)``.

    The decoupling is checked at ``samples`` random parameter points
    (off-diagonal entries and diagonal spread below ``rtol`` of the largest
    entry); a coupled fixture raises.

    Raises
    ------
    ValueError
        The linearisation couples the error components (not ``beta I``).
    """
    lin = fixture_linearise(fixture, user, sigma=sigma)
    m = fixture.m
    fns = [sp.lambdify(_ARGS, M, "numpy") for M in (lin.B_e, lin.B_m, lin.B_h)]
    rng = np.random.default_rng(seed)
    for _ in range(samples):
        pt = (rng.uniform(1e-3, 1), rng.uniform(0, 1), rng.uniform(0, 0.95),
              rng.uniform(0.1, 3), rng.uniform(1, 100), rng.uniform(0, 10))
        for name, fn in zip(("B_e", "B_m", "B_h"), fns):
            with np.errstate(all="ignore"):
                Mc = np.asarray(fn(*pt), dtype=complex).reshape(m, m)
            if not (np.all(np.isfinite(Mc)) and np.all(Mc.imag == 0)):
                raise ValueError(f"fixture {fixture.name!r}: its linearisation {name} is "
                                 f"not real and finite ({Mc.tolist()} at c, c_tau, k_d, F, "
                                 f"s, K_h = {[round(v, 4) for v in pt]}): the fixture's "
                                 "expressions (D, u or the reference) are undefined at "
                                 "the point the loop is linearised at")
            M = Mc.real
            scale = max(float(np.max(np.abs(M))), 1e-300)
            if np.max(np.abs(M - M[0, 0] * np.eye(m))) > rtol * scale:
                raise ValueError(f"fixture {fixture.name!r}: {name} couples the error "
                                 f"components ({M.tolist()} at c, c_tau, k_d, F, s, K_h = "
                                 f"{[round(v, 4) for v in pt]}); the scalar loop does not "
                                 "apply")
    scal = [M[0, 0] for M in (lin.B_e, lin.B_m, lin.B_h)]
    return sp.lambdify(_ARGS, scal, "numpy"), scal


def decoupled_derivation(fixture, user):
    """:func:`decoupled_coefficients` at ``sigma0`` as the analyses use it,
    kept in the on-disk cache of fixture derivations
    (:mod:`symbolic.fixture_cache`).

    Returns
    -------
    coefficients : callable or None
        ``(c, c_tau, k_d, force, error_scale, human_gain) -> (beta_e,
        beta_m, beta_h)``; None for a coupled fixture.
    coupled : str or None
        For a coupled fixture, why (the text after ``"fixture NAME: "`` of
        :func:`decoupled_coefficients`' ValueError); else None.
    beta_e_zero : bool or None
        ``beta_e`` vanishes identically (sympy); None for a coupled fixture.
    """
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")
    from .fixture_cache import cached_derivation

    def build():
        try:
            coeff, scal = decoupled_coefficients(fixture, user)
        except ValueError as exc:
            msg = str(exc)
            if "couples the error" not in msg:
                raise
            head = f"fixture {fixture.name!r}: "
            return {"coefficients": None}, {
                "coupled": msg[len(head):] if msg.startswith(head) else msg,
                "beta_e_zero": None}
        return {"coefficients": coeff}, {"coupled": None,
                                         "beta_e_zero": bool(sp.simplify(scal[0]) == 0)}
    fns, vals, _ = cached_derivation(fixture, user, "decoupled", build)
    return fns["coefficients"], vals["coupled"], vals["beta_e_zero"]


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(24)


def fixture_rotation_factor(fixture, user, term="m"):
    """Per-tick factor of the moving reference on the fixture's (``"m"``)
    or the human's (``"h"``) term, for a fixture with one error coordinate.

    ``kappa(A) = (1 / (T beta^0)) int_0^T beta(tau; A) dtau`` with
    ``beta(tau; A)`` the derivative of :func:`fixture_rate` (moving) in
    ``e_m`` (``f_h``) along the reference, by 24-node Gauss-Legendre
    quadrature (exact to rounding for the smooth integrands of a tick).
    The lambdified derivative is kept in the on-disk cache of fixture
    derivations (:mod:`symbolic.fixture_cache`).

    Returns
    -------
    callable or None
        ``f(c, c_tau, k_d, force, error_scale, human_gain, T, age)``
        (arrays broadcast), the call signature of
        :func:`symbolic.cache.numeric_derivation`'s ``rotation``; ``None``
        when the factor is identically one (a reference at rest or
        straight: the derivative does not depend on ``tau`` or the age).
    """
    if fixture.m != 1:
        raise ValueError(f"fixture {fixture.name!r} has m={fixture.m} error "
                         "coordinates (the rotation factor is for m = 1)")
    if fixture.sigma_rate is None:
        return None
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")
    from .fixture_cache import cached_derivation

    fns, vals, _ = cached_derivation(
        fixture, user, "rotation_factor",
        lambda: _rotation_functions(fixture, user, term), term=str(term))
    if vals["one"]:
        return None
    return _kappa(fns["b"], fns["b0"])


def _rotation_functions(fixture, user, term):
    """The sympy part of :func:`fixture_rotation_factor`: ``b(args, T,
    tau, A)`` and ``b0(args)`` lambdified, and whether the factor is
    identically one."""
    rate, var = fixture_rate(fixture, user, moving=True)
    which = var["e_m"] if term == "m" else var["f_h"]
    if not which:
        return {}, {"one": True}
    zero = {x: 0 for x in var["e"] + var["e_m"] + var["f_h"]}
    age = var["A_m"] if term == "m" else var["A_h"]
    other = var["A_h"] if term == "m" else var["A_m"]
    b = _xreplace(_xreplace(sp.diff(rate[0, 0], which[0]), zero),
                  {_sigma: fixture.sigma0, other: 0})
    b0 = _xreplace(b, {_tau: 0, age: 0})
    fb = sp.lambdify(_ARGS + (T, _tau, age), b, "numpy", cse=True)
    f0 = sp.lambdify(_ARGS, b0, "numpy")
    # identically one?  b(tau, A) = b0 at random points (a moving frame turns
    # by c F sigma_rate T per tick: O(1e-3) changes, far above rounding)
    rng = np.random.default_rng(0)
    pts = [(rng.uniform(0.01, 1), rng.uniform(0, 0.9), rng.uniform(0.05, 0.9),
            rng.uniform(0.1, 3), rng.uniform(1, 100), rng.uniform(0.1, 5),
            rng.uniform(1e-3, 1e-2), rng.uniform(1e-3, 1e-2), rng.uniform(1, 20))
           for _ in range(4)]
    one = all(abs(float(fb(*q[:8], q[8])) - float(f0(*q[:6])))
              <= 1e-13 * abs(float(f0(*q[:6]))) for q in pts)
    return ({} if one else {"b": fb, "b0": f0}), {"one": bool(one)}


def _kappa(fb, f0):
    """The quadrature of :func:`fixture_rotation_factor` over ``fb``."""
    def kappa(c_, ct, kd, F_, s_, Kh, T_, A):
        args = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in
                                     (c_, ct, kd, F_, s_, Kh, T_, A)))
        tot = 0.0
        for xg, wg in zip(_GL_NODES, _GL_WEIGHTS):
            tt = 0.5 * args[6] * (xg + 1.0)
            tot = tot + 0.5 * wg * np.asarray(fb(*args[:7], tt, args[7]), dtype=float)
        b0v = np.asarray(f0(*args[:6]), dtype=float) + np.zeros_like(tot)
        # a term that vanishes (the human's at c_tau = 0: scale c c_tau) has
        # no factor; 1 keeps the product beta kappa at its value, zero
        live = np.abs(b0v) > 1e-12 * np.abs(args[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(live, tot / np.where(live, b0v, 1.0), 1.0)
    return kappa


def local_sigma_rate(fixture):
    """``1 / |r'(sigma0)|``: the parameter rate per unit speed of a curve at
    its ``sigma0`` (exact for a curve of constant ``|r'|``, a helix), or the
    fixture's own :attr:`sigma_rate` when it has one; None for a fixture
    without a one-parameter reference."""
    if fixture.sigma_rate is not None:
        return fixture.sigma_rate
    if fixture.reference is None or len(fixture.params) != 1:
        return None
    # kept on the instance, as Fixture.numeric keeps its functions: the
    # sympy derivative took 1.2 ms of every call of the helix tube's m x m
    # arrays (fixture_tick_matrices asks for it on each call; 2.1 ms a call)
    memo = fixture.__dict__.get("_local_sigma_rate")
    if memo is not None and memo[0] == (fixture.reference, fixture.params, fixture.sigma0):
        return memo[1]
    r_s = sp.Matrix(fixture.reference).diff(fixture.params[0])
    speed = sp.sqrt((r_s.T * r_s)[0, 0]).xreplace({fixture.params[0]: fixture.sigma0})
    out = sp.Float(1) / sp.Float(float(speed))
    fixture.__dict__["_local_sigma_rate"] = ((fixture.reference, fixture.params,
                                              fixture.sigma0), out)
    return out


def reference_variation(fixture, *, arc=0.05, points=17):
    """How the linearisation of a curve without a uniform motion varies along
    its reference: the frozen model (linearised at ``sigma0`` as if the
    curve moved uniformly with its local speed and curvature there,
    :func:`local_sigma_rate`) is exact only where they are constant.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    arc : float, optional
        Length of reference (m, or rad) either side of ``sigma0`` sampled
        (clipped to the fixture's bounds): 0.05 m is about 6 s of motion at
        the paths' nominal speed ``c F`` = 8 mm/s.
    points : int, optional

    Returns
    -------
    dict or None
        None for a fixture with a uniform motion (its own ``sigma_rate``) or
        without a one-parameter reference; else ``sigma`` (the window),
        ``speed``, ``curvature``, ``torsion`` (each ``(min, max)`` over the
        window; ``|r'|``, 1/m, 1/m) and ``varies`` (any of them not constant
        to 1e-9 relative, curvature and torsion to 1e-9 of ``max(|k|, 1)``):
        then the loop along the reference is time-varying and the frozen
        model's results are not proved for it.  Non-finite values (the
        reference undefined in the window) count as varying.
    """
    if fixture.sigma_rate is not None or fixture.reference is None \
            or len(fixture.params) != 1:
        return None
    sig = fixture.params[0]
    r = sp.Matrix(fixture.reference)
    if r.shape[0] < 3:
        r = r.col_join(sp.zeros(3 - r.shape[0], 1))
    d1, d2 = r.diff(sig), r.diff(sig, 2)
    d3 = r.diff(sig, 3)
    raw = sp.lambdify(sig, [d1, d2, d3], modules="numpy")

    def fn(x):
        try:
            return [np.asarray(v, dtype=complex).reshape(-1) * np.ones(3)
                    for v in raw(np.float64(x))]
        except (ArithmeticError, ValueError, TypeError):
            return [np.full(3, np.nan, dtype=complex)] * 3
    s0 = float(fixture.sigma0)
    with np.errstate(all="ignore"):
        v0 = fn(s0)[0]
    sp0 = float(np.linalg.norm(v0.real))
    half = arc / sp0 if np.isfinite(sp0) and sp0 > 0 else arc
    lo, hi = s0 - half, s0 + half
    b = getattr(fixture, "bounds", None)
    if b is not None:
        lo, hi = max(lo, b[0]), min(hi, b[1])
    grid = np.unique(np.concatenate([np.linspace(lo, hi, points), [s0]]))
    sp_, ka, ta = [], [], []
    with np.errstate(all="ignore"):
        for x in grid:
            a1, a2, a3 = fn(x)
            if np.any(np.abs(a1.imag) + np.abs(a2.imag) + np.abs(a3.imag) > 0):
                a1 = a2 = a3 = np.full(3, np.nan)
            a1, a2, a3 = a1.real, a2.real, a3.real
            n1 = np.float64(np.linalg.norm(a1))
            cr = np.cross(a1, a2)
            ncr = np.float64(np.linalg.norm(cr))
            sp_.append(n1)
            ka.append(ncr / n1 ** 3 if n1 > 0 else np.nan)
            ta.append(np.dot(cr, a3) / ncr ** 2 if ncr > 0 else 0.0)
    sp_, ka, ta = (np.asarray(v, dtype=float) for v in (sp_, ka, ta))

    def spread(v, scale):
        return not np.all(np.isfinite(v)) or float(np.ptp(v)) > 1e-9 * scale
    ok = np.all(np.isfinite(sp_))
    varies = bool(not ok or spread(sp_, float(np.max(np.abs(sp_)))) or
                  spread(ka, max(1.0, float(np.nanmax(np.abs(ka))))) or
                  spread(ta, max(1.0, float(np.nanmax(np.abs(ta))))))

    def rng(v):
        return (float(np.nanmin(v)), float(np.nanmax(v))) if np.any(np.isfinite(v)) \
            else (float("nan"), float("nan"))
    return dict(sigma=(float(grid[0]), float(grid[-1])), sigma0=s0, speed=rng(sp_),
                curvature=rng(ka), torsion=rng(ta), varies=varies)


def frozen_note(fixture):
    """The printouts' and notes' sentence for a fixture whose linearisation
    varies along its reference (:func:`reference_variation`), or ``""``."""
    memo = fixture.__dict__.setdefault("_vfstab_frozen", {})
    if "note" not in memo:
        memo["note"] = _frozen_note(reference_variation(fixture))
    return memo["note"]


def _frozen_note(v):
    if not v or not v["varies"]:
        return ""
    k, t, w = v["curvature"], v["torsion"], v["sigma"]
    return (f"NOT proved for the moving reference: the loop is linearised at sigma0 = "
            f"{v['sigma0']:g} with the frozen model (uniform motion with the speed and "
            f"curvature there), but along the reference (sigma {w[0]:.4g} to {w[1]:.4g}) "
            f"the curvature varies from {k[0]:.4g} to {k[1]:.4g} 1/m (torsion "
            f"{t[0]:.4g} to {t[1]:.4g}, speed |r'| {v['speed'][0]:.4g} to "
            f"{v['speed'][1]:.4g}): the loop is time-varying, and the stable sets and "
            "margins are the frozen model's")


def fixture_tick_matrices(fixture, user, *, sigma_rate=None):
    r"""The ``m x m`` per-tick matrices of a moving reference.

    The mean over the application tick of the rate's derivatives along the
    reference moving at the nominal speed (:func:`fixture_rate` with
    ``moving=True``):

    .. math::

        \bar B_m(A) = \frac1T \int_0^T \frac{\partial \dot e}{\partial e_m}
        (\tau; A_m = A)\, d\tau, \qquad
        \bar B_h(A) = \frac1T \int_0^T \frac{\partial \dot e}{\partial f_h}
        (\tau; A_h = A)\, d\tau,

    and ``bar B_e`` the mean of ``d edot / d e`` over the tick (ages 0), by
    24-node Gauss-Legendre quadrature of the complex-step derivatives of the
    lambdified rate (exact to rounding; tested against the sympy derivative
    of :func:`fixture_rotation_factor` for ``m = 1``): the frame transport between the
    sample (``A`` ticks old) and the application that :func:`fixture_rotation_factor`
    gives as the scalar ``kappa(A)`` for ``m = 1`` (``bar B_m(A) = kappa(A)
    B_m`` there).  In the frame of a curve that turns about its tangent at the
    rate ``w`` (a helix tube) ``bar B_m(A)`` is ``B_m`` turned by about
    ``w T (A + 1/2)``: the sample's correction is applied in the frame it
    was measured in.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    sigma_rate : float, optional
        Default :func:`local_sigma_rate`.

    Returns
    -------
    callable or None
        ``f(c, c_tau, k_d, force, error_scale, human_gain, T, age, term)``
        with ``term`` one of ``"e"``, ``"m"``, ``"h"``, returning
        ``(..., m, m)`` arrays (``age`` broadcast with the parameters);
        None without a moving reference or when the derivatives do not
        depend on the time into the tick or the age (checked at 4 random
        points to 1e-13 relative: a reference at rest or straight).  The
        lambdified rate is kept in the on-disk cache of fixture derivations
        (:mod:`symbolic.fixture_cache`).
    """
    rate_s = local_sigma_rate(fixture) if sigma_rate is None else sigma_rate
    if rate_s is None:
        return None
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")
    from .fixture_cache import cached_derivation

    m = fixture.m
    fns, vals, _ = cached_derivation(
        fixture, user, "tick_matrices",
        lambda: _tick_functions(fixture, user, rate_s), sigma_rate=float(rate_s))
    if vals["static"]:
        return None
    at = _tick_jacobians(fns["rate"], m, user)
    terms = tuple(vals["terms"])

    def tick_matrix(c_, ct, kd, F_, s_, Kh, T_, A, term):
        if term not in terms:
            raise ValueError(f"term={term!r} is not one of {terms}")
        args = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in
                                     (c_, ct, kd, F_, s_, Kh, T_, A)))
        # the 24 nodes in one evaluation of the rate (a leading axis: one
        # call per error coordinate instead of 24), each node's time
        # formed as before; the weighted sum in the nodes' order
        nodes = (_GL_NODES + 1.0).reshape((-1,) + (1,) * args[6].ndim)
        at_nodes = at(term, args[:7], 0.5 * args[6] * nodes, args[7])
        out = np.zeros(args[0].shape + (m, m))
        for g, wg in enumerate(_GL_WEIGHTS):
            out += 0.5 * wg * at_nodes[g]
        return out
    return tick_matrix


def _tick_jacobians(fr, m, user):
    """``at(term, args, tau, A)``: the complex-step derivatives of the
    lambdified rate ``fr`` (:func:`fixture_tick_matrices`)."""
    nv = 3 * m if user == "human" else 2 * m
    offset = {"e": 0, "m": m, "h": 2 * m}
    h = 1e-100

    def jac(term, args, tt, am, ah):
        cols = []
        for j in range(m):
            x = [0.0] * nv
            x[offset[term] + j] = 1j * h
            val = fr(*args, tt, am, ah, *x)
            cols.append([np.asarray(val[i][0] if isinstance(val, list) else val[i, 0]).imag / h
                         + np.zeros(np.shape(tt)) for i in range(m)])
        return np.moveaxis(np.asarray(cols, dtype=float), (0, 1), (-1, -2))

    def at(term, args, tt, A):
        if term == "e":
            return jac(term, args, tt, 0.0, 0.0)
        if term == "m":
            return jac(term, args, tt, A, 0.0)
        return jac(term, args, tt, 0.0, A)
    return at


def _tick_functions(fixture, user, rate_s):
    """The sympy part of :func:`fixture_tick_matrices`: the lambdified rate
    and whether its derivatives are static."""
    rate, var = fixture_rate(fixture, user, moving=True, sigma_rate=rate_s)
    m = fixture.m
    rate = _xreplace(rate, {_sigma: fixture.sigma0})
    allv = var["e"] + var["e_m"] + var["f_h"]
    # one lambdified rate (common subexpressions shared), differentiated by
    # the complex step: d f/d x_j = Im f(x + i h e_j) / h, exact to rounding
    # for an analytic rate (no cancellation; h = 1e-100)
    fr = sp.lambdify(_ARGS + (T, _tau, var["A_m"], var["A_h"]) + tuple(allv), rate,
                     "numpy", cse=True)
    at = _tick_jacobians(fr, m, user)
    terms = [t for t in ("e", "m", "h") if t != "h" or user == "human"]
    # identically static?  (a reference at rest or straight: the derivatives
    # do not depend on tau or the age; a moving frame turns by c F
    # sigma_rate T per tick, O(1e-3) changes, far above rounding)
    rng = np.random.default_rng(0)
    static = True
    for _ in range(4):
        q = (rng.uniform(0.01, 1), rng.uniform(0, 0.9), rng.uniform(0.05, 0.9),
             rng.uniform(0.1, 3), rng.uniform(1, 100), rng.uniform(0.1, 5),
             rng.uniform(1e-3, 1e-2))
        tq, aq = rng.uniform(1e-3, 1e-2), rng.uniform(1, 20)
        for term in terms:
            v1, v0 = at(term, q, tq, aq), at(term, q, 0.0, 0.0)
            if np.any(np.abs(v1 - v0) > 1e-13 * np.maximum(np.abs(v0).max(), 1e-300)):
                static = False
    return {"rate": fr}, {"static": bool(static), "terms": terms}
