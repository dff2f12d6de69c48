r"""Sympy checks of three statements of the paper.

* Eq. (15): the matrix ``R_xyz`` of the Steady Hand kinematics is the
  transpose of ``Rx(theta1) Ry(theta2)``: with the tool orientation
  ``R = Rx(theta1) Ry(theta2)`` (tool frame to base frame), ``R_xyz = R'``
  maps base-frame vectors to tool-frame coordinates, so eq. (13) expresses
  the base ``z`` preferred direction (eq. 12) in the tool frame as the third
  column of ``R_xyz``.
* Eq. (16): with ``n`` the closest direction on the cone to the tool axis
  ``z``, the error ``u = [0; z x n]`` meets the paper's consistency condition
  ``[D] u = 0`` for ``D`` of eq. (12), in the base and in the tool frame;
  for a cone direction at another azimuth it does not.
* Section III: eq. (8) with the direction of eq. (10) is a pure subspace
  motion constraint: the law is eq. (8) with ``D`` replaced by the single
  direction ``D_c``, so for ``c_tau = 0`` the velocity lies in
  ``span(D_c)``, and the projection is invariant to the scale of ``D_c``
  (eqs. (9) and (10) give the same law wherever ``f != 0``).

Each function returns sympy expressions that simplify to zero (tested in
``tests/test_symbolic_paper.py``).  The four derivations are made once per
process (``symbolic/DERIVATION.md``'s generation, the doctests and the tests
ask for them) and each call gets its own copy.
"""

from __future__ import annotations

import functools

import sympy as sp

__all__ = [
    "rx",
    "ry",
    "eq15_matrix",
    "eq15_residual",
    "closest_cone_azimuth",
    "eq16_residual",
    "subspace_residuals",
]

theta1, theta2 = sp.symbols("theta1 theta2", real=True)
gamma = sp.Symbol("gamma", positive=True)
delta, phi, phi2 = sp.symbols("delta phi phi2", real=True)


def _copy(value):
    """A copy of the mutable parts (matrices, dicts, tuples of them); sympy
    expressions are immutable and shared."""
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return tuple(_copy(v) for v in value)
    if isinstance(value, sp.MatrixBase):
        return value.copy()
    return value


def _once(fn):
    """``fn()`` (no arguments) derived once per process; every call returns
    a copy of the result (:func:`_copy`)."""
    cached = functools.lru_cache(maxsize=None)(fn)

    @functools.wraps(fn)
    def once():
        return _copy(cached())
    once.cache_clear = cached.cache_clear
    return once


def rx(t):
    """Rotation about x by ``t`` (rad), sympy Matrix."""
    return sp.Matrix([[1, 0, 0], [0, sp.cos(t), -sp.sin(t)],
                      [0, sp.sin(t), sp.cos(t)]])


def ry(t):
    """Rotation about y by ``t`` (rad), sympy Matrix."""
    return sp.Matrix([[sp.cos(t), 0, sp.sin(t)], [0, 1, 0],
                      [-sp.sin(t), 0, sp.cos(t)]])


def eq15_matrix(t1=theta1, t2=theta2):
    """``R_xyz`` exactly as printed in eq. (15) of the paper."""
    c1, s1, c2, s2 = sp.cos(t1), sp.sin(t1), sp.cos(t2), sp.sin(t2)
    return sp.Matrix([[c2, s1 * s2, -c1 * s2],
                      [0, c1, s1],
                      [s2, -s1 * c2, c1 * c2]])


@_once
def eq15_residual():
    """``R_xyz - (Rx(theta1) Ry(theta2))'``, simplified (zero matrix).

    Examples
    --------
    >>> eq15_residual()
    Matrix([
    [0, 0, 0],
    [0, 0, 0],
    [0, 0, 0]])
    """
    return sp.simplify(eq15_matrix() - (rx(theta1) * ry(theta2)).T)


def _sph(theta, az):
    return sp.Matrix([sp.sin(theta) * sp.cos(az),
                      sp.sin(theta) * sp.sin(az), sp.cos(theta)])


@_once
def closest_cone_azimuth():
    """First and second derivative of ``z . n(phi2)`` in ``phi2`` at ``phi``.

    ``z`` at cone angle ``gamma + delta`` and azimuth ``phi``; ``n(phi2)`` on
    the cone of half-angle ``gamma``.  The closest cone direction maximises
    ``z . n``: the first derivative vanishes at ``phi2 = phi`` and the
    second is ``-sin(gamma) sin(gamma + delta) < 0`` there.

    Returns
    -------
    (sympy.Expr, sympy.Expr)
    """
    z = _sph(gamma + delta, phi)
    n = _sph(gamma, phi2)
    g = z.dot(n)
    d1 = sp.simplify(sp.diff(g, phi2).subs(phi2, phi))
    d2 = sp.simplify(sp.diff(g, phi2, 2).subs(phi2, phi))
    return d1, d2


@_once
def eq16_residual():
    """``[D] u`` for eq. (16), closest and non-closest cone directions.

    Returns
    -------
    dict
        ``"base"``: ``e3 . (z x n)`` with ``n`` the closest cone direction
        (zero); ``"tool"``: the same in tool coordinates, ``(R_xyz e3) .
        ((R_xyz z) x (R_xyz n))`` (zero); ``"other_azimuth"``: ``e3 . (z x
        n(phi2))`` for a cone direction at azimuth ``phi2`` (nonzero unless
        ``phi2 = phi``).  ``[D]u = D (D'u)`` for the unit ``D`` of eq. (12),
        so these scalars are the whole residual.

    Examples
    --------
    >>> r = eq16_residual()
    >>> r["base"], r["tool"]
    (0, 0)
    """
    z = _sph(gamma + delta, phi)
    n = _sph(gamma, phi)
    e3 = sp.Matrix([0, 0, 1])
    D6 = sp.Matrix([0, 0, 0, 0, 0, 1])  # eq. (12)
    u6 = sp.Matrix.vstack(sp.zeros(3, 1), z.cross(n))  # eq. (16)
    base = sp.simplify((D6.T * u6)[0, 0])
    R = eq15_matrix()
    tool = sp.simplify((R * e3).dot((R * z).cross(R * n)))
    other = sp.simplify(e3.dot(z.cross(_sph(gamma, phi2))))
    return {"base": base, "tool": tool, "other_azimuth": other}


@_once
def subspace_residuals():
    """Residuals of the subspace-constraint remark of section III.

    Eq. (10) yields one vector ``D_c`` (any direction, as ``f`` and ``u``
    vary), and the law is eq. (8) with ``D = D_c``, so it suffices to check
    the projector identities for a generic nonzero 3-vector ``g = D_c``
    (symbols ``g1, g2, g3``) and force ``f``, and then the planar path
    geometry of :mod:`symbolic.derive` for the direction of motion.

    Returns
    -------
    dict
        ``"complement"``: ``<g> v`` for ``c_tau = 0`` (zero vector: the hard
        fixture moves in ``span(D_c)``); ``"span"``: ``[g] v - v`` (zero);
        ``"scale"``: ``[lambda g] - [g]`` for a symbol ``lambda > 0`` (zero:
        eqs. (9) and (10), which differ by the factor ``||f||``, give the
        same law); ``"path_direction"``: ``v x D_c`` for the hard fixture on
        the path with eq. (10) written out (zero vector: the motion is along
        ``D_c``, part along the path and part toward it).

    Examples
    --------
    >>> r = subspace_residuals()
    >>> all(m.is_zero_matrix for m in r.values())
    True
    """
    f = sp.Matrix(sp.symbols("f1:4", real=True))
    g = sp.Matrix(sp.symbols("g1:4", real=True))
    c, lam = sp.symbols("c lambda", positive=True)
    I3 = sp.eye(3)

    def span(M):
        return M * M.T / (M.T * M)[0, 0]  # eq. (4), one nonzero column

    def zero(M):
        return M.applyfunc(sp.cancel)

    P = span(g)
    v0 = c * P * f  # eq. (8) with D = D_c = g, c_tau = 0
    # the path: tangent t, normal n, force F t + f_h n, u = -e_m n
    psi, e_m, f_h = sp.symbols("psi e_m f_h", real=True)
    F, k_d = sp.symbols("F k_d", positive=True)
    t = sp.Matrix([sp.cos(psi), sp.sin(psi), 0])
    n = sp.Matrix([-sp.sin(psi), sp.cos(psi), 0])
    fp = F * t + f_h * n
    fnorm = sp.sqrt(F ** 2 + f_h ** 2)
    Dc = (1 - k_d) * span(t) * fp + k_d * fnorm * (I3 - span(t)) * (-e_m * n)
    vp = c * span(Dc) * fp  # eq. (8), c_tau = 0, D = D_c of eq. (10)
    return {
        "complement": zero((I3 - P) * v0),
        "span": zero(P * v0 - v0),
        "scale": zero(span(lam * g) - P),
        "path_direction": sp.simplify(vp.cross(Dc)),
    }
