r"""Sympy derivation of the linearised fixture loop from the control law.

Nothing here types in the linear model: the normal (error-changing)
velocity is built from the fixture law, eq. (8) with the closed-loop
direction ``D_g`` of eq. (11), in the paper's 6-D twist/wrench coordinates,
for each task geometry and user model; it is then differentiated about the
reference.

Tasks
-----
``"path"`` (section V, eq. 17)
    A straight reference line with generic tangent angle ``psi`` in the x-y
    plane: tangent ``t = [cos psi, sin psi, 0]``, normal
    ``n = [-sin psi, cos psi, 0]``; the tool is ``e`` (signed) along ``n``
    from its closest point, ``D = [t; 0]`` (eq. 17), the error vector
    measured in error units ``u = s (closest point - tool) = -e_m n`` with
    the measured error ``e_m = s e`` (held sample).  The error rate is
    ``de/dt = n . v`` (for a curved path this is still exact, the gradient of
    the distance to the curve being the normal at the closest point;
    curvature enters the discrete step only at second order in ``T``).
``"rcm"`` (section IV, eqs. 12, 16)
    The tool axis ``z`` on the unit sphere at cone angle ``gamma + delta``
    and azimuth ``phi``; ``n`` the closest direction on the reference cone
    (same azimuth, angle ``gamma``); ``D = [0 0 0 0 0 1]'`` (eq. 12, base
    ``z``); the error ``u = s [0; z_m x n]`` (eq. 16) with ``z_m`` the tool
    axis at the held measured deviation ``delta_m = e_m / s``.  The tool axis
    moves as ``dz/dt = omega x z`` (``omega`` the angular part of ``v``) and
    the error rate is ``d delta/dt = -(dz/dt)_3 / sin(gamma + delta)``.

Users
-----
``"perfect"``: the force (torque) is ``F`` along the preferred direction.
``"human"``: in addition a corrective force (torque) ``f_h`` along the
error-increasing direction (``n`` for the path; ``e_phi``, the axis whose
rotation increases the cone angle, for the RCM), ``f_h = -K_h e[k - d_h]``
on the true error.

Linearisation
-------------
About the reference (``e = e_m = f_h = 0``) the normal velocity is

.. math::  v_n = \beta_e e + \beta_m e_m + \beta_h f_h + O(2),

and the derivation returns the sympy expressions of ``beta_e`` (zero),
``beta_m`` and ``beta_h``, the fixture loop gain ``a = -s beta_m`` and the
human loop gain ``h = K_h beta_h``.  The robot applies each command ``d``
ticks later, ``e[k+1] = e[k] + T v_n[k-d]``; :func:`tick_model` assembles
the shift-register state space in sympy for small delays (and lifts it to
the frame rate for ``N > 1``).

Rotating error frame
--------------------
The coefficients above are taken with the sample, the command and the
tool at the same place.  On the cone the reference itself moves: the tool
turns about base z at ``Omega = c F`` while a command waits (sensor
latency, hold, servo delay), and the correction axis of eq. (16) is the
azimuthal direction *at the sample*.  :func:`rotating_rate` writes the rate
during the application tick about the uniformly rotating reference, with
the sample ``A_m`` ticks old and the human's torque axis ``A_h`` ticks old;
:func:`rotating_frame` linearises it along the reference and integrates
over the tick, giving factors ``kappa(A) = (sin((A+1) alpha) -
sin(A alpha)) / alpha`` (``alpha = c F T``) on the static per-tick gains
``T beta``; they are 1 for the straight path.  :func:`tick_model` puts
``kappa(d + L N + i)`` on the fixture's command formed at tick ``i`` of a
frame and ``kappa(d)`` on the human's.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import sympy as sp

from .timing import Structure

__all__ = [
    "SYMBOLS",
    "Linearisation",
    "linearise",
    "normal_velocity",
    "tick_model",
    "characteristic_polynomial",
    "numeric_coefficients",
    "RotatingFrame",
    "rotating_rate",
    "rotating_frame",
    "numeric_rotation_factor",
    "KAPPA",
    "DELTA",
]

# --------------------------------------------------------------------------
# symbols (positive where the physics says so)
# --------------------------------------------------------------------------
c = sp.Symbol("c", positive=True)  # admittance gain, m/(N s) or rad/(N m s)
c_tau = sp.Symbol("c_tau", nonnegative=True)  # in [0, 1]
k_d = sp.Symbol("k_d", nonnegative=True)  # in [0, 1)
F = sp.Symbol("F", positive=True)  # nominal force (N) or torque (N m)
T = sp.Symbol("T", positive=True)  # servo period, s
s = sp.Symbol("s", positive=True)  # error scale, unit per m (or per rad)
K_h = sp.Symbol("K_h", nonnegative=True)  # human gain, N/m or N m/rad
a = sp.Symbol("a", positive=True)  # fixture loop gain, 1/s
h = sp.Symbol("h", nonnegative=True)  # human loop gain, 1/s
z = sp.Symbol("z")  # shift operator (tick or frame)
# geometry and linearisation variables
psi = sp.Symbol("psi", real=True)  # path tangent angle, rad
gamma = sp.Symbol("gamma", positive=True)  # cone half-angle, rad
phi = sp.Symbol("phi", real=True)  # tool azimuth, rad
e = sp.Symbol("e", real=True)  # true error, m or rad
e_m = sp.Symbol("e_m", real=True)  # held measured error, error units
f_h = sp.Symbol("f_h", real=True)  # human corrective force/torque
r = sp.Symbol("r", real=True)  # closed-loop input (reference offset)
x = sp.Symbol("x", real=True)  # fixture error input (loop kind)
# rotating error frame (section "Rotating error frame" of the module doc)
Omega = sp.Symbol("Omega", real=True)  # reference rate about base z, rad/s
tau = sp.Symbol("tau", nonnegative=True)  # time into the application tick, s
A_m = sp.Symbol("A_m", integer=True, nonnegative=True)  # fixture age, ticks
A_h = sp.Symbol("A_h", integer=True, nonnegative=True)  # human age, ticks
alpha = sp.Symbol("alpha", positive=True)  # Omega T, turn per tick, rad
sigma = sp.Symbol("sigma", real=True)  # path: arclength of the tool, m
V = sp.Symbol("V", real=True)  # path: reference speed along the line, m/s
#: Per-tick rotation factor ``kappa(age)`` of the tick model (display form).
KAPPA = sp.Function("kappa")

#: The named symbols of the derivation.
SYMBOLS = dict(c=c, c_tau=c_tau, k_d=k_d, F=F, T=T, s=s, K_h=K_h, a=a, h=h,
               z=z, psi=psi, gamma=gamma, phi=phi, e=e, e_m=e_m, f_h=f_h,
               r=r, x=x, Omega=Omega, tau=tau, A_m=A_m, A_h=A_h,
               alpha=alpha, sigma=sigma, V=V)

#: LaTeX names used by the report.
LATEX_NAMES = {c_tau: r"c_\tau", k_d: "k_d", K_h: "K_h", e_m: "e_m",
               f_h: "f_h", psi: r"\psi", gamma: r"\gamma", phi: r"\varphi",
               Omega: r"\Omega", tau: r"\tau", A_m: "A_m", A_h: "A_h",
               alpha: r"\alpha", sigma: r"\sigma"}

#: Argument order of the lambdified coefficient functions.
_ARGS = (c, c_tau, k_d, F, s, K_h)


# --------------------------------------------------------------------------
# the fixture law in sympy, eqs. (4), (5), (8), (11)
# --------------------------------------------------------------------------
def _span_apply(D, w):
    """``[D] w`` for a single nonzero column ``D`` (eq. 4, full rank)."""
    return D * ((D.T * w)[0, 0] / (D.T * D)[0, 0])


def _fixture_velocity(f, D, u):
    """Eq. (8) with ``D_g`` of eq. (11); ``f, D, u`` 6x1 sympy matrices."""
    fnorm = sp.sqrt((f.T * f)[0, 0])
    fD = _span_apply(D, f)
    uK = u - _span_apply(D, u)  # <D> u, eq. (5)
    Dg = (1 - k_d) * fD + k_d * fnorm * uK  # eq. (11)
    fg = _span_apply(Dg, f)  # [D_g] f
    return c * (fg + c_tau * (f - fg))  # eq. (8): c([D_g] + c_tau <D_g>) f


def _sph(theta, az):
    return sp.Matrix([sp.sin(theta) * sp.cos(az),
                      sp.sin(theta) * sp.sin(az), sp.cos(theta)])


def _stack(top, bottom):
    return sp.Matrix.vstack(top, bottom)


@functools.lru_cache(maxsize=None)
def normal_velocity(task, user):
    """Nonlinear error rate ``v_n(e, e_m, f_h)`` from eqs. (8), (11).

    Parameters
    ----------
    task : {"path", "rcm"}
    user : {"perfect", "human"}

    Returns
    -------
    sympy.Expr
        The rate of change of the true error (m/s or rad/s) as a function of
        the true error ``e``, the held measured error ``e_m`` (error units)
        and, for ``user="human"``, the corrective force ``f_h`` (N or N m);
        geometry symbols ``psi`` (path) or ``gamma, phi`` (cone) appear.

    Examples
    --------
    >>> v = normal_velocity("path", "perfect")
    >>> sorted(str(x) for x in v.free_symbols)
    ['F', 'c', 'c_tau', 'e_m', 'k_d', 'psi']
    """
    _check_task_user(task, user)
    fh = f_h if user == "human" else sp.Integer(0)
    zero3 = sp.zeros(3, 1)
    if task == "path":
        t = sp.Matrix([sp.cos(psi), sp.sin(psi), 0])
        nvec = sp.Matrix([-sp.sin(psi), sp.cos(psi), 0])
        D = _stack(t, zero3)  # eq. (17)
        f = _stack(F * t + fh * nvec, zero3)
        # u = s (closest point - tool) with the held sample: -e_m n
        u = _stack(-e_m * nvec, zero3)
        v = _fixture_velocity(f, D, u)
        return nvec.dot(v[:3, 0])  # de/dt = n . v
    # RCM cone
    theta = gamma + e
    zt = _sph(theta, phi)  # current tool axis
    ncone = _sph(gamma, phi)  # closest cone direction (same azimuth)
    zm = _sph(gamma + e_m / s, phi)  # tool axis at the held measurement
    e3 = sp.Matrix([0, 0, 1])
    # e_phi = e3 x z / |e3 x z|: rotation about it increases the cone angle
    ephi = sp.Matrix([-sp.sin(phi), sp.cos(phi), 0])
    D = sp.Matrix([0, 0, 0, 0, 0, 1])  # eq. (12)
    f = _stack(zero3, F * e3 + fh * ephi)
    u = _stack(zero3, s * zm.cross(ncone))  # eq. (16), in error units
    v = _fixture_velocity(f, D, u)
    omega = v[3:, 0]
    zdot = omega.cross(zt)
    return -zdot[2] / sp.sin(theta)  # d(theta)/dt, theta = acos(z_3)


def _check_task_user(task, user):
    if task not in ("path", "rcm"):
        raise ValueError(f"task={task!r} is not one of ('rcm', 'path')")
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")


def _partial_at_reference(expr, var, others):
    """d expr / d var at the reference, substituting the others first."""
    sub = expr.subs({o: 0 for o in others})
    return sp.simplify(sp.diff(sub, var).subs(var, 0))


@dataclass(frozen=True)
class Linearisation:
    """Linearised error rate of one task and user (sympy).

    Attributes
    ----------
    task, user : str
    rate : sympy.Expr
        Nonlinear normal velocity ``v_n(e, e_m, f_h)``.
    rate_at_reference : sympy.Expr
        ``v_n(0, 0, 0)`` (zero: the reference is an equilibrium).
    beta_e : sympy.Expr
        ``dv_n/de`` at the reference (1/s).
    beta_m : sympy.Expr
        ``dv_n/de_m`` at the reference (m/s, or rad/s, per error unit).
    beta_h : sympy.Expr
        ``dv_n/df_h`` at the reference (m/(N s) or rad/(N m s)); zero for
        the perfect user.
    loop_gain : sympy.Expr
        Fixture loop gain ``a = -s beta_m`` (1/s).
    human_gain : sympy.Expr
        Human loop gain ``h = K_h beta_h`` (1/s).
    """

    task: str
    user: str
    rate: sp.Expr
    rate_at_reference: sp.Expr
    beta_e: sp.Expr
    beta_m: sp.Expr
    beta_h: sp.Expr
    loop_gain: sp.Expr
    human_gain: sp.Expr

    def coefficients(self):
        """``{b_e: beta_e, b_m: beta_m, b_h: beta_h}`` for substitution."""
        return {_B_E: self.beta_e, _B_M: self.beta_m, _B_H: self.beta_h}


@functools.lru_cache(maxsize=None)
def linearise(task, user):
    """Linearise the error rate of eqs. (8), (11) about the reference.

    Cached per ``(task, user)``.

    Parameters
    ----------
    task : {"path", "rcm"}
    user : {"perfect", "human"}

    Returns
    -------
    Linearisation

    Examples
    --------
    >>> lin = linearise("path", "perfect")
    >>> lin.beta_e, lin.rate_at_reference
    (0, 0)
    >>> sp.factor(lin.loop_gain)
    F*c*k_d*s*(c_tau - 1)/(k_d - 1)
    """
    _check_task_user(task, user)
    rate = normal_velocity(task, user)
    variables = (e, e_m, f_h) if user == "human" else (e, e_m)
    ref = {v: 0 for v in variables}
    r0 = sp.simplify(rate.subs(ref))
    betas = {}
    for var in variables:
        others = [o for o in variables if o is not var]
        betas[var] = _partial_at_reference(rate, var, others)
    beta_h = betas.get(f_h, sp.Integer(0))
    lg = sp.simplify(-s * betas[e_m])
    hg = sp.simplify(K_h * beta_h) if user == "human" else sp.Integer(0)
    return Linearisation(task, user, rate, r0, betas[e], betas[e_m], beta_h,
                         lg, hg)


@functools.lru_cache(maxsize=None)
def numeric_coefficients(task, user):
    """Lambdified ``(beta_e, beta_m, beta_h)`` of :func:`linearise`.

    The functions are generated with ``sympy.lambdify(..., cse=True)`` from
    the sympy linearisation; their arguments are
    ``(c, c_tau, k_d, force, error_scale, human_gain)`` (numpy arrays that
    broadcast).  Cached per ``(task, user)``.

    Returns
    -------
    callable
        ``f(c, c_tau, k_d, force, error_scale, human_gain) -> (beta_e,
        beta_m, beta_h)``; entries may be Python zeros where the derivative
        vanishes identically.

    Examples
    --------
    >>> fn = numeric_coefficients("path", "perfect")
    >>> [float(b) for b in fn(0.004, 0.3, 0.5, 2.0, 1.0, 0.0)]
    [0.0, -0.0056, 0.0]
    """
    lin = linearise(task, user)
    exprs = [lin.beta_e, lin.beta_m, lin.beta_h]
    return sp.lambdify(_ARGS, exprs, modules="numpy", cse=True)


# --------------------------------------------------------------------------
# the rotating error frame: linearisation about the moving reference
# --------------------------------------------------------------------------
def _age_symbol(user_term):
    return A_m if user_term == "m" else A_h


@functools.lru_cache(maxsize=None)
def rotating_rate(task, user):
    r"""Error rate during the application tick, about the moving reference.

    The command computed from a held sample is applied ``A`` ticks after the
    sample was taken (``A_m``: servo delay, latency and the position in the
    frame; ``A_h`` for the human's corrective force, see
    :func:`rotating_frame`), while the reference keeps moving under the
    nominal force.  ``tau`` in ``[0, T]`` is the time into the application
    tick, measured from its start.

    * RCM cone: the tool axis at time ``tau`` is at cone angle
      ``gamma + e`` and azimuth ``phi + Omega tau`` (``Omega`` the rate about
      base z); the held sample was taken at azimuth
      ``phi_m = phi - Omega T A_m``: ``z_m`` at angle ``gamma + e_m / s``
      and ``n_m`` on the cone, both at ``phi_m``, ``u = s [0; z_m x n_m]``
      (eq. 16); the human's corrective torque acts about
      ``e_phi(phi - Omega T A_h)``.  The rate is
      ``-(omega x z(tau))_3 / sin(gamma + e)``.
    * Path: the tool at arclength ``sigma + V tau`` along the straight line
      (tangent angle ``psi``), the sample taken at ``sigma - V T A_m``; the
      rate is ``n . v``.

    Parameters
    ----------
    task : {"path", "rcm"}
    user : {"perfect", "human"}

    Returns
    -------
    sympy.Expr
        The rate (m/s or rad/s) in ``e, e_m, f_h, tau, A_m, A_h`` and the
        reference rate symbol ``Omega`` (cone) or ``V`` (path).

    Examples
    --------
    >>> sorted(str(q) for q in rotating_rate("rcm", "perfect").free_symbols)
    ['A_m', 'F', 'Omega', 'T', 'c', 'c_tau', 'e', 'e_m', 'gamma', 'k_d', 'phi', 's', 'tau']
    """
    _check_task_user(task, user)
    fh = f_h if user == "human" else sp.Integer(0)
    zero3 = sp.zeros(3, 1)
    if task == "path":
        t = sp.Matrix([sp.cos(psi), sp.sin(psi), 0])
        nvec = sp.Matrix([-sp.sin(psi), sp.cos(psi), 0])
        D = _stack(t, zero3)  # eq. (17)
        f = _stack(F * t + fh * nvec, zero3)
        # held sample of the tool when it was at arclength sigma - V T A_m
        tool_m = (sigma - V * T * A_m) * t + (e_m / s) * nvec
        # orthogonal projection on the line (t . t = 1 by trigsimp)
        closest_m = t * sp.trigsimp((t.T * tool_m)[0, 0])
        u = _stack(s * (closest_m - tool_m), zero3)
        v = _fixture_velocity(f, D, u)
        return nvec.dot(v[:3, 0])  # de/dt = n . v
    phi_t = phi + Omega * tau  # tool azimuth during the application tick
    phi_m = phi - Omega * T * A_m  # azimuth at the fixture's sample
    phi_h = phi - Omega * T * A_h  # azimuth of the human's torque axis
    theta = gamma + e
    zt = _sph(theta, phi_t)
    zm = _sph(gamma + e_m / s, phi_m)
    nm = _sph(gamma, phi_m)  # closest cone direction to z_m
    e3 = sp.Matrix([0, 0, 1])
    ephi_h = sp.Matrix([-sp.sin(phi_h), sp.cos(phi_h), 0])
    D = sp.Matrix([0, 0, 0, 0, 0, 1])  # eq. (12)
    f = _stack(zero3, F * e3 + fh * ephi_h)
    u = _stack(zero3, s * zm.cross(nm))  # eq. (16), in error units
    v = _fixture_velocity(f, D, u)
    omega = v[3:, 0]
    return -omega.cross(zt)[2] / sp.sin(theta)


@dataclass(frozen=True)
class RotatingFrame:
    r"""Linearisation of one task and user about the moving reference.

    Attributes
    ----------
    task, user : str
    rate : sympy.Expr
        :func:`rotating_rate`.
    reference_velocity : sympy.Matrix
        The law's output at the reference (6x1 twist; ``e = e_m = f_h = 0``).
    rate_symbol : sympy.Symbol
        ``Omega`` (cone: rad/s about base z) or ``V`` (path: m/s along the
        line).
    rate_value : sympy.Expr
        Its value from the reference twist (``c F`` for both tasks).
    beta_e, beta_m, beta_h : sympy.Expr
        ``d rate / d(e, e_m, f_h)`` at the reference, functions of ``tau``
        and the ages.
    kappa_m, kappa_h : sympy.Expr
        Per-tick factors on the fixture and human terms: the mean of
        ``beta_m`` (``beta_h``) over the application tick divided by its
        static value (:func:`linearise`), in ``alpha = Omega T`` and the age
        ``A_m`` (``A_h``); ``1`` for the path; ``kappa_h = 1`` for the
        perfect user (no such term).
    kappa_product : sympy.Expr
        ``kappa_m`` in product form (sum-to-product of the derived
        difference of sines; checked equal), the form evaluated
        numerically.
    kappa_series : sympy.Expr
        ``kappa_m`` to first order in ``alpha`` at a fixed turn
        ``Delta = alpha A_m`` (``Delta`` as the symbol ``Delta``).
    """

    task: str
    user: str
    rate: sp.Expr
    reference_velocity: sp.Matrix
    rate_symbol: sp.Symbol
    rate_value: sp.Expr
    beta_e: sp.Expr
    beta_m: sp.Expr
    beta_h: sp.Expr
    kappa_m: sp.Expr
    kappa_h: sp.Expr
    kappa_product: sp.Expr
    kappa_series: sp.Expr

    @property
    def rotates(self):
        """True when the factors are not identically one (the cone)."""
        return self.kappa_m != 1 or self.kappa_h != 1


#: Turn of the error frame from the sample to the application, ``alpha A``.
DELTA = sp.Symbol("Delta", real=True)


@functools.lru_cache(maxsize=None)
def _rotation_factor(dyn, static, sym):
    """``kappa = (1 / (T static)) int_0^T dyn d tau`` with ``sym`` (the
    reference's rate) replaced by ``alpha / T``; ``1`` where ``static`` is 0
    (:func:`rotating_frame`).

    Cached on the expressions (sympy's structural equality): the human and
    the perfect user of a task have the same ``beta_m(tau)``, whose
    integration and simplification are ~0.5 s of CPU."""
    if static == 0:
        return sp.Integer(1)
    k = sp.simplify(sp.integrate(dyn, (tau, 0, T)) / (T * static))
    return sp.simplify(k.subs(sym, alpha / T))


@functools.lru_cache(maxsize=None)
def _product_and_series(k_m):
    """The product form of ``kappa_m`` (checked equal to it) and its series
    to first order in ``alpha`` at the turn ``Delta = alpha A_m``
    (:func:`rotating_frame`; cached on ``kappa_m`` as
    :func:`_rotation_factor`).

    Raises
    ------
    RuntimeError
        If the product form is not ``kappa_m``.
    """
    from sympy.simplify.fu import TR9

    k_prod = sp.factor(TR9(sp.expand_trig(k_m))) if k_m != 1 else k_m
    if sp.simplify(sp.expand_trig(k_prod - k_m)) != 0:
        raise RuntimeError(f"product form {k_prod} != {k_m}")
    if k_m != 1:
        at_turn = sp.expand_trig(sp.expand(k_m.subs(A_m, DELTA / alpha)))
        ser = sp.series(at_turn, alpha, 0, 2).removeO()
        k_ser = sp.simplify(ser)
    else:
        k_ser = k_m
    return k_prod, k_ser


@functools.lru_cache(maxsize=None)
def rotating_frame(task, user):
    r"""Per-tick rotation factors of the loop gains, derived from the law.

    About the moving reference (tool on the path or cone, nominal force
    ``F``), the error rate at time ``tau`` into the tick in which a command
    is applied is, to first order,

    .. math::  \dot e(\tau) = \beta_e(\tau) e + \beta_m(\tau) e_m
               + \beta_h(\tau) f_h ,

    and the error changes over that tick by
    ``T (kappa_m beta_m^0 e_m + kappa_h beta_h^0 f_h)`` with ``beta^0`` the
    static coefficients of :func:`linearise` and
    ``kappa = (1 / (T beta^0)) int_0^T beta(tau) d tau``.  First order is
    exact here: at the reference the angular velocity is ``Omega e3``
    (checked), which leaves the cone angle unchanged whatever the state, so
    only the input coefficients, taken along the reference, enter; the
    azimuth's own perturbation multiplies the input and is second order.
    Integrating over the tick with a constant angular velocity is what the
    exact rotation ``exp(T [omega]x)`` of the canonical simulator does.

    For the cone (``alpha = Omega T = c F T``):
    ``kappa(A) = (sin((A + 1) alpha) - sin(A alpha)) / alpha``
    ``= cos((A + 1/2) alpha) sin(alpha/2) / (alpha/2)``;
    ``kappa(0) = sin(alpha) / alpha`` is the exact-rotation factor of a
    command applied at once.  For the path (straight reference) both factors
    are 1.  The ages follow from the timing (:mod:`symbolic.timing`): the
    fixture's command computed at tick ``i`` of a frame from the sample
    ``L`` frames old is applied ``A_m = d + L N + i`` ticks after the
    sample; the human's corrective torque acts about the azimuthal direction
    of the tick it is computed in (``models.simulate``: the normal seen now,
    from the error seen ``d_h`` ticks earlier), so ``A_h = d``.

    Cached per ``(task, user)``.

    Parameters
    ----------
    task : {"path", "rcm"}
    user : {"perfect", "human"}

    Returns
    -------
    RotatingFrame

    Raises
    ------
    RuntimeError
        If a consistency check of the derivation fails (the reference not a
        uniform motion along the preferred direction, ``beta_e`` not zero,
        or the coefficients at zero age and ``tau = 0`` not those of
        :func:`linearise`).

    Examples
    --------
    >>> rf = rotating_frame("rcm", "perfect")
    >>> rf.rate_value, rf.kappa_m
    (F*c, (-sin(A_m*alpha) + sin(alpha*(A_m + 1)))/alpha)
    >>> rotating_frame("path", "human").kappa_m
    1
    """
    _check_task_user(task, user)
    lin = linearise(task, user)
    rate = rotating_rate(task, user)
    zero3 = sp.zeros(3, 1)
    # the law's output at the reference
    if task == "path":
        t = sp.Matrix([sp.cos(psi), sp.sin(psi), 0])
        D = _stack(t, zero3)
        v0 = _fixture_velocity(_stack(F * t, zero3), D, sp.zeros(6, 1))
        v0 = sp.simplify(v0)
        sym, val = V, sp.simplify(t.dot(v0[:3, 0]))
        ok = sp.simplify(v0[:3, 0] - val * t).is_zero_matrix \
            and v0[3:, 0].is_zero_matrix
    else:
        e3 = sp.Matrix([0, 0, 1])
        D = sp.Matrix([0, 0, 0, 0, 0, 1])
        v0 = sp.simplify(_fixture_velocity(_stack(zero3, F * e3), D,
                                           sp.zeros(6, 1)))
        sym, val = Omega, sp.simplify(v0[5, 0])
        ok = v0[:5, 0].is_zero_matrix
    if not ok:
        raise RuntimeError(f"{task}: the reference is not a uniform motion "
                           f"along the preferred direction: {list(v0)}")
    variables = (e, e_m, f_h) if user == "human" else (e, e_m)
    betas = {}
    for var in variables:
        others = [o for o in variables if o is not var]
        betas[var] = _partial_at_reference(rate, var, others)
    b_e, b_m = betas[e], betas[e_m]
    b_h = betas.get(f_h, sp.Integer(0))
    if b_e != 0:
        raise RuntimeError(f"{task}/{user}: beta_e(tau) = {b_e} is not zero")
    start = {tau: 0, A_m: 0, A_h: 0}
    for dyn, static in ((b_m, lin.beta_m), (b_h, lin.beta_h)):
        if sp.simplify(dyn.subs(start) - static) != 0:
            raise RuntimeError(f"{task}/{user}: {dyn} at zero age is not the "
                               f"static coefficient {static}")

    k_m = _rotation_factor(b_m, lin.beta_m, sym)
    k_h = _rotation_factor(b_h, lin.beta_h, sym)
    k_prod, k_ser = _product_and_series(k_m)
    return RotatingFrame(task, user, rate, v0, sym, val, b_e, b_m, b_h,
                         k_m, k_h, k_prod, k_ser)


@functools.lru_cache(maxsize=None)
def numeric_rotation_factor(task, user):
    """Lambdified ``kappa`` of :func:`rotating_frame` (product form).

    Returns
    -------
    callable or None
        ``f(c, c_tau, k_d, force, error_scale, human_gain, T, age) ->
        kappa`` (numpy arrays that broadcast; ``age`` in ticks), the factor
        of a command applied ``age`` ticks after the state it was formed
        from (the fixture's ``kappa_m`` and the human's ``kappa_h`` are the
        same function of the age; tested); ``None`` when the factors are
        identically 1 (the path).

    Examples
    --------
    >>> fn = numeric_rotation_factor("rcm", "perfect")
    >>> round(float(fn(5.0, 0.0, 0.5, 0.2, 1.0, 0.0, 1 / 300, 0)), 9)
    0.999998148
    >>> numeric_rotation_factor("path", "perfect") is None
    True
    """
    rf = rotating_frame(task, user)
    if not rf.rotates:
        return None
    age = sp.Symbol("age", integer=True, nonnegative=True)
    expr = rf.kappa_product.subs(A_m, age).subs(alpha, rf.rate_value * T)
    return sp.lambdify(_ARGS + (T, age), expr, modules="numpy", cse=True)


# --------------------------------------------------------------------------
# shift-register state space in sympy, for small structures
# --------------------------------------------------------------------------
_B_E, _B_M, _B_H = sp.symbols("beta_e beta_m beta_h", real=True)


def _state_symbols(st):
    names = st.state_names()
    return [sp.Symbol(n.replace("[", "_").replace("]", "")
                      .replace("(", "").replace(")", ""), real=True)
            for n in names]


def _kappa_of_age(task, user):
    """``age -> kappa(age)``: 1 (no rotation) or ``KAPPA(age)``."""
    if not rotating_frame(task, user).rotates:
        return lambda age: sp.Integer(1)
    return KAPPA


def _kappa_values(task, user, expr):
    """Replace every ``KAPPA(age)`` in ``expr`` by its derived expression in
    ``c, F, T`` (:func:`rotating_frame`)."""
    rf = rotating_frame(task, user)
    k = rf.kappa_m.subs(alpha, rf.rate_value * T)
    return expr.replace(KAPPA, lambda age: k.subs(A_m, age))


def tick_model(task, user, structure, *, kind="closed", display=False):
    """Sympy state space of the canonical loop for a small structure.

    Written as explicit update equations of the tick model, composed over a
    frame of ``N`` ticks with the fixture input held, and differentiated
    (``jacobian``) into matrices: no matrix is typed in.  Per tick

    * ``v[k] = beta_e e[k] + kappa(d + L N + i) beta_m x
      + kappa(d) beta_h f_h[k]`` at tick ``i`` of the frame,
      ``f_h[k] = -K_h e[k - d_h]`` (human user only), with the rotation
      factors ``kappa(age)`` of :func:`rotating_frame` (identically 1 for
      the path);
    * ``e[k+1] = e[k] + T v[k - d]``; the delay lines shift by one;

    and at the end of a frame the frame-sample register shifts in the error
    at the frame start.  The fixture input is ``x = e_m - r``
    (``kind="closed"``, input ``r``, output ``e_m``) or the free input ``x``
    (``kind="loop"``, output ``-e_m``), with the held measured error
    ``e_m = s e[(j-L)N]``.

    Parameters
    ----------
    task, user : str
    structure : Structure
        Timing counts (keep ``d, d_h, L N`` and ``N`` small: the lifted
        expressions grow with ``N``).
    kind : {"closed", "loop"}
    display : bool
        If true, return the matrices in the loop gains ``a`` and ``h``
        (``beta_m = -a/s``, ``beta_h = h/K_h``, ``beta_e`` its derived value)
        and the rotation factors as ``kappa(age)`` (:data:`KAPPA`) instead
        of the primitive symbols.

    Returns
    -------
    dict
        ``A, B, C, D`` (sympy Matrices), ``states`` (tuple of str).

    Examples
    --------
    >>> from symbolic.timing import Structure
    >>> m = tick_model("path", "perfect", Structure(1, 1, 0, 0), display=True)
    >>> m["A"].tolist()
    [[1, T], [-a, 0]]
    """
    if kind not in ("closed", "loop"):
        raise ValueError(f"kind={kind!r} is not one of ('closed', 'loop')")
    if not isinstance(structure, Structure):
        raise TypeError("structure must be a symbolic.timing.Structure")
    m = _tick_model(task, user, structure, kind, display)
    if not display and rotating_frame(task, user).rotates:
        for name in ("A", "B", "C"):
            m[name] = _kappa_values(task, user, m[name])
    return m


def _tick_model(task, user, structure, kind, display):
    """:func:`tick_model` with the rotation factors left as ``KAPPA(age)``."""
    lin = linearise(task, user)
    st = structure
    d, N = st.servo_delay_ticks, st.sensor_ticks
    X = _state_symbols(st)
    nt = st.n_tick
    inp = r if kind == "closed" else x
    y = s * X[st.sensor_index]  # held measured error e_m, frame start
    xin = (y - r) if kind == "closed" else x

    kap = _kappa_of_age(task, user)
    L = st.latency_frames

    def tick(vals, i):
        ecur = vals[0]
        vcmd = _B_E * ecur + kap(d + L * N + i) * _B_M * xin
        if user == "human":
            eh = vals[st.human_index]
            vcmd += kap(d) * _B_H * (-K_h * eh)
        vapp = vcmd if d == 0 else vals[d]
        new = [ecur + T * vapp]
        new += [vcmd] + vals[1:d] if d else []
        m = st.error_line
        new += ([ecur] + vals[1 + d:d + m]) if m else []
        return [sp.expand(q) for q in new] + vals[nt:]

    vals = list(X)
    for i in range(N):
        vals = tick(vals, i)
    if st.frame_line:
        vals = vals[:nt] + [X[0]] + list(X[nt:nt + st.frame_line - 1])
    A = sp.Matrix(vals).jacobian(X)
    B = sp.Matrix(vals).jacobian([inp])
    if kind == "closed":
        C = sp.Matrix([[y]]).jacobian(X)
    else:
        C = sp.Matrix([[-y]]).jacobian(X)
    D = sp.zeros(1, 1)
    if display:
        sub = {_B_M: -a / s, _B_H: h / K_h, _B_E: lin.beta_e}
    else:
        sub = lin.coefficients()
    A, B, C = (sp.simplify(M.subs(sub)) for M in (A, B, C))
    return dict(A=A, B=B, C=C, D=D, states=st.state_names())


def characteristic_polynomial(task, user, structure, *, display=True):
    """Sympy characteristic polynomial ``det(z I - A)`` of the closed loop.

    Parameters
    ----------
    task, user : str
    structure : Structure
        Small timing counts (see :func:`tick_model`).
    display : bool
        Express it in the loop gains ``a, h`` and the rotation factors
        ``kappa(age)`` (default) or in the primitive symbols
        ``c, c_tau, k_d, F, s, K_h, T``.

    Returns
    -------
    sympy.Poly
        Monic polynomial in ``z`` (the frame shift when ``N > 1``).

    Examples
    --------
    >>> from symbolic.timing import Structure
    >>> p = characteristic_polynomial("path", "perfect", Structure(1, 1, 0, 0))
    >>> p.all_coeffs()
    [1, -1, T*a]
    """
    if not isinstance(structure, Structure):
        raise TypeError("structure must be a symbolic.timing.Structure")
    m = _tick_model(task, user, structure, "closed", display)
    p = m["A"].charpoly(z).as_expr()
    if not display and rotating_frame(task, user).rotates:
        p = _kappa_values(task, user, p)
    return p.as_poly(z)
