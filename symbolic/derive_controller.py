r"""Sympy derivation of the admittance controller's own dynamics (issue 13).

Three elements enter the tick model of :mod:`symbolic.derive`
(:mod:`symbolic.controller` assembles them in numpy):

* the force filter ``tau_f y' + y = f`` (``tau_f = 1/(2 pi f_c)``) and the
  velocity loop ``tau_v w' + w = v`` (``tau_v = 1/(2 pi f_v)``): solved with
  ``sympy.dsolve`` with the input held over a tick (zero-order hold), the
  exact update ``y[k] = y[k-1] + (1 - exp(-T/tau)) (u[k] - y[k-1])``;
* the virtual mass, ``m_v dv/dt + v/c_dir = f`` along each direction of
  eq. (8), i.e. ``dv/dt = (m_v Y)^{-1} (Y f - v)`` with ``Y = c([D_g] +
  c_tau <D_g>)``: over a tick with ``f`` and ``D_g`` held, ``v[k] = Phi
  v[k-1] + (I - Phi) Y f[k]``, ``Phi = exp(-T (m_v Y)^{-1})``.  Since
  ``[D_g]`` and ``<D_g>`` are complementary projectors the exponential is
  ``exp(-T/(m_v c)) [D_g] + exp(-T/(m_v c c_tau)) <D_g>`` (checked here:
  ``(m_v Y)^{-1}`` is the sum of the projectors over ``m_v c`` and
  ``m_v c c_tau``).  The update is then linearised about the reference in
  the 6-D coordinates of the law (the same ``D_g(e_m)`` of eq. (11) as
  :func:`symbolic.derive.normal_velocity`), with the previous velocity
  ``v_0 + v_n n`` (``v_0`` the reference twist, ``n`` the error-changing
  direction: the path's normal, the cone's azimuthal axis ``e_phi``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import sympy as sp

from . import derive as _d

__all__ = ["ControllerDerivation", "controller_dynamics", "first_order_zoh"]

tau_l = sp.Symbol("tau", positive=True)  # lag time constant, s
m_v = sp.Symbol("m_v", positive=True)  # virtual mass, kg or kg m^2
v_n = sp.Symbol("v_n", real=True)  # previous normal velocity (perturbation)
f_c = sp.Symbol("f_c", positive=True)  # force filter cut-off, Hz
f_v = sp.Symbol("f_v", positive=True)  # velocity-loop bandwidth, Hz
_t = sp.Symbol("t", nonnegative=True)
_y0 = sp.Symbol("y_0", real=True)
_u = sp.Symbol("u", real=True)


def first_order_zoh():
    """Exact one-tick update of ``tau y' + y = u`` with ``u`` held.

    Returns
    -------
    gain : sympy.Expr
        ``beta`` of ``y(T) = y(0) + beta (u - y(0))``, from ``sympy.dsolve``
        (``1 - exp(-T/tau)``).
    """
    y = sp.Function("y")
    sol = sp.dsolve(sp.Eq(tau_l * y(_t).diff(_t) + y(_t), _u), y(_t),
                    ics={y(0): _y0})
    yT = sp.simplify(sol.rhs.subs(_t, _d.T))
    beta = sp.simplify(sp.diff(yT, _u))
    # affine form check: y(T) = y0 + beta (u - y0)
    if sp.simplify(yT - (_y0 + beta * (_u - _y0))) != 0:  # pragma: no cover
        raise AssertionError("the lag update is not y0 + beta (u - y0)")
    return beta


@dataclass(frozen=True)
class ControllerDerivation:
    """The derived controller elements of one task (sympy).

    Attributes
    ----------
    task : str
    lag_gain : sympy.Expr
        ``beta(tau) = 1 - exp(-T/tau)`` of a first-order lag, held input.
    force_filter_gain : sympy.Expr
        ``beta_f`` at ``tau = 1/(2 pi f_c)``.
    velocity_loop_gain : sympy.Expr
        ``alpha_v`` at ``tau = 1/(2 pi f_v)``.
    mass_exponential : sympy.Matrix
        ``Phi`` of the virtual mass at the reference ``D_g`` (6x6).
    mass_previous : sympy.Expr
        ``d v_n[k] / d v_n[k-1]`` at the reference.
    mass_input : dict
        ``d v_n[k] / d var`` for ``var`` in ``(e_m, f_h)`` divided by the
        massless law's coefficient (:func:`symbolic.derive.linearise`).
    mass_gain : sympy.Expr
        ``beta_m = 1 - d v_n[k]/d v_n[k-1]``.
    mass_time_constant : sympy.Expr
        ``-T / log(1 - beta_m)`` (``m_v c c_tau``).
    kappa_projection : bool
        ``kappa(A) = Re(K_0 e^{j A alpha})`` holds (sympy).
    """

    task: str
    lag_gain: sp.Expr
    force_filter_gain: sp.Expr
    velocity_loop_gain: sp.Expr
    mass_exponential: sp.Matrix
    mass_previous: sp.Expr
    mass_input: dict
    mass_gain: sp.Expr
    mass_time_constant: sp.Expr
    kappa_projection: bool


def _projector(D):
    return D * D.T / (D.T * D)[0, 0]


@functools.lru_cache(maxsize=None)
def controller_dynamics(task):
    """Derive the three controller elements for ``task`` (cached).

    Parameters
    ----------
    task : {"path", "rcm"}

    Returns
    -------
    ControllerDerivation

    Examples
    --------
    >>> cd = controller_dynamics("path")
    >>> cd.mass_time_constant
    c*c_tau*m_v
    """
    _d._check_task_user(task, "human")
    c, c_tau, k_d, F, T = _d.c, _d.c_tau, _d.k_d, _d.F, _d.T
    e_m, f_h, s = _d.e_m, _d.f_h, _d.s
    beta = first_order_zoh()
    bf = sp.simplify(beta.subs(tau_l, 1 / (2 * sp.pi * f_c)))
    bv = sp.simplify(beta.subs(tau_l, 1 / (2 * sp.pi * f_v)))
    zero3 = sp.zeros(3, 1)
    if task == "path":
        t = sp.Matrix([1, 0, 0])  # psi = 0 (the rate does not depend on it)
        nvec = sp.Matrix([0, 1, 0])
        D = _d._stack(t, zero3)
        f = _d._stack(F * t + f_h * nvec, zero3)
        u = _d._stack(-e_m * nvec, zero3)
        ndir = _d._stack(nvec, zero3)
    else:  # the cone at azimuth 0: e_phi = e_y, measured error along it
        gamma = _d.gamma
        e3 = sp.Matrix([0, 0, 1])
        ephi = sp.Matrix([0, 1, 0])
        ncone = _d._sph(gamma, 0)
        zm = _d._sph(gamma + e_m / s, 0)
        D = sp.Matrix([0, 0, 0, 0, 0, 1])
        f = _d._stack(zero3, F * e3 + f_h * ephi)
        u = _d._stack(zero3, s * zm.cross(ncone))
        ndir = _d._stack(zero3, ephi)
    # D_g of eq. (11), as in symbolic.derive._fixture_velocity
    fnorm = sp.sqrt((f.T * f)[0, 0])
    uK = u - _d._span_apply(D, u)
    Dg = (1 - k_d) * _d._span_apply(D, f) + k_d * fnorm * uK
    P = _projector(Dg)
    Q = sp.eye(6) - P
    Y = c * (P + c_tau * Q)
    e1 = sp.exp(-T / (m_v * c))
    e2 = sp.exp(-T / (m_v * c * c_tau))
    ref = {e_m: 0, f_h: 0}
    # the closed-form exponential: (m_v Y)^{-1} = P/(m_v c) + Q/(m_v c c_tau)
    P0, Q0, Y0 = (sp.simplify(M.subs(ref)) for M in (P, Q, Y))
    inv = P0 / (m_v * c) + Q0 / (m_v * c * c_tau)
    if sp.simplify(m_v * Y0 * inv - sp.eye(6)) != sp.zeros(6, 6) or \
            sp.simplify(P0 * P0 - P0) != sp.zeros(6, 6):  # pragma: no cover
        raise AssertionError("(m_v Y)^{-1} is not P/(m_v c) + Q/(m_v c c_tau)")
    Phi0 = e1 * P0 + e2 * Q0
    # one tick: v[k] = Phi v[k-1] + (I - Phi) Y f, previous v = v0 + v_n n
    v0 = Y0 * f.subs(ref)
    Phi = e1 * P + e2 * Q
    vnew = Phi * (v0 + v_n * ndir) + (sp.eye(6) - Phi) * (Y * f)
    rate = (ndir.T * vnew)[0, 0]
    variables = (v_n, e_m, f_h)
    grads = {}
    for var in variables:
        sub = rate.subs({o: 0 for o in variables if o is not var})
        grads[var] = sp.simplify(sp.diff(sub, var).subs(var, 0))
    lin = _d.linearise(task, "human")
    massless = {e_m: lin.beta_m, f_h: lin.beta_h}
    ratio = {str(k): sp.simplify(grads[k] / massless[k]) for k in (e_m, f_h)}
    gain = sp.simplify(1 - grads[v_n])
    tc = sp.simplify(-T / sp.expand_log(sp.log(grads[v_n]), force=True))
    kappa_ok = _rotating_lag_check()
    return ControllerDerivation(task, beta, bf, bv, Phi0, grads[v_n], ratio,
                                gain, tc, kappa_ok)


def _rotating_lag_check():
    r"""``kappa(A) == Re(K_0 e^{j A alpha})``, ``K_0 = (e^{j alpha} - 1)/(j
    alpha)``: the cone's factors as the projection of a twist whose axis
    has aged ``A`` ticks in the frame turning with the reference (the basis
    of the 2-D state of a base-frame lag, :mod:`symbolic.controller`)."""
    al, A = _d.alpha, sp.Symbol("A", nonnegative=True)
    kappa = _d.rotating_frame("rcm", "perfect").kappa_m.subs(_d.A_m, A)
    K0 = (sp.exp(sp.I * al) - 1) / (sp.I * al)
    proj = sp.re(sp.expand_complex(K0 * sp.exp(sp.I * A * al)))
    return sp.simplify(sp.expand_trig(proj - kappa)) == 0


@functools.lru_cache(maxsize=None)
def delay_free_polynomials():
    r"""Characteristic polynomials of the delay-free loops with one element.

    The tick models of :mod:`symbolic.controller` written in sympy for
    ``d = L = d_h = 0``, ``N = 1`` (path; the cone's turn in the last
    entry), from ``det(z I - A)``:

    ``"force_filter"``
        operator (``h = c c_tau K_h``), states ``(e, y)``;
    ``"virtual_mass"``, ``"velocity_loop"``
        perfect user, states ``(e, mu)`` / ``(e, w)`` (the same lag in front
        of the integrator, with ``beta_m`` or ``alpha_v``);
    ``"velocity_loop_cone"``
        perfect user on the cone, base-frame lag, states ``(e, xi_re,
        xi_im)``: ``xi' = rho e^{j alpha} xi + alpha_v v``, rate
        ``Re(K_0 xi')``.

    Returns
    -------
    dict of sympy.Poly in ``z``
    """
    z, T, a, h = _d.z, _d.T, _d.a, _d.h
    b = sp.Symbol("beta", positive=True)
    al = _d.alpha
    out = {}
    # force filter: y' = (1-b) y + b (-K e); e' = e + T(-a e + beta_h y')
    bh, K = sp.Symbol("beta_h", positive=True), _d.K_h
    A = sp.Matrix([[1 - T * a - T * bh * b * K, T * bh * (1 - b)],
                   [-b * K, 1 - b]])
    out["force_filter"] = sp.factor_terms(sp.expand(
        (z * sp.eye(2) - A).det().subs(bh * K, h).subs(K * bh, h))).as_poly(z)
    # lag in front of the integrator: mu' = (1-b) mu - b a e; e' = e + T mu'
    A = sp.Matrix([[1 - T * b * a, T * (1 - b)], [-b * a, 1 - b]])
    p = sp.expand((z * sp.eye(2) - A).det()).as_poly(z)
    out["virtual_mass"] = out["velocity_loop"] = p
    # cone, base-frame velocity lag (rho = 1 - b)
    rho = 1 - b
    ca, sa = sp.cos(al), sp.sin(al)
    k0r, k0i = sa / al, (1 - ca) / al
    Xr = [-b * a, rho * ca, -rho * sa]  # rows of xi' over (e, xi_re, xi_im)
    Xi = [0, rho * sa, rho * ca]
    rate = [k0r * Xr[i] - k0i * Xi[i] for i in range(3)]
    A = sp.Matrix([[1 + T * rate[0], T * rate[1], T * rate[2]], Xr, Xi])
    p = sp.expand(sp.simplify((z * sp.eye(3) - A).det()))
    out["velocity_loop_cone"] = sp.collect(sp.trigsimp(p), z).as_poly(z)
    return out
