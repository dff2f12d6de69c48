"""Guidance virtual-fixture control law (Marayong et al., eqs. 2-11).

The admittance law of the paper is

.. math::

    v = c\\,([D] + c_\\tau \\langle D \\rangle)\\, f            \\qquad (8)

with the projections onto the column space of the preferred-direction
matrix ``D`` and onto its orthogonal complement,

.. math::

    [D] = D (D'D)^+ D' \\quad (4), \\qquad
    \\langle D \\rangle = I - [D] \\quad (5).

The closed-loop fixture replaces ``D`` by the preferred direction

.. math::

    D_g = (1 - k_d) [D] f + k_d \\lVert f \\rVert \\langle D \\rangle u  \\qquad (11)

where ``u`` is the signed error from the tool to the reference.

Array conventions (numpy 2 ``linalg`` style)
--------------------------------------------
* ``f`` and ``u`` have shape ``(..., m)``: a force (or wrench) and an error
  in ``R^m`` with any leading batch axes.  ``m`` is 2 for a planar path, 3 for
  rotations, 6 for twists.
* ``D`` has shape ``(..., m, n)``: ``n`` preferred directions as columns.  A
  one-dimensional ``D`` of shape ``(m,)`` is a single preferred direction.  A
  batch of single directions is passed as ``D[..., None]`` (shape
  ``(..., m, 1)``); an array of shape ``(B, m)`` is always read as one
  ``B x m`` matrix, never as ``B`` directions.
* Leading axes of ``f``, ``D``, ``u`` and of array-valued gains broadcast
  against each other; no Python loop runs over the batch.

Rank tolerance
--------------
``[D]`` is computed from the singular value decomposition ``D = U S V'``:
``[D] = U_r U_r'`` with ``U_r`` the left singular vectors whose singular
values exceed ``rtol * s_max``.  The default ``rtol = max(m, n) * eps`` is the
default of :func:`numpy.linalg.matrix_rank` and :func:`numpy.linalg.pinv`
(numpy >= 2), so ``[D]`` equals ``D @ pinv(D.T @ D) @ D.T`` wherever that is
well conditioned, and ``D = 0`` gives ``[D] = 0``.  For a single direction
``d`` this reduces to ``[d] = d d' / (d'd)`` for ``d != 0`` and ``0`` for
``d = 0``.  The closed-loop direction ``D_g`` is treated as the zero
direction when ``||D_g|| <= m * eps * ||f|| * ((1 - k_d) + k_d ||u||)``, the
rounding level of eq. (11); this is what makes ``f = 0`` give ``v = 0``
(section III: the fixture is undefined at zero force, and the law returns the
limit ``v = 0`` rather than NaN).
"""

from __future__ import annotations

import numbers

import numpy as np

from ._checks import broadcast_shapes_named, check_range, real_array

__all__ = [
    "span",
    "kernel",
    "closed_loop_direction",
    "fixture_velocity",
    "consistency_residual",
    "is_consistent",
]

_EPS = np.finfo(float).eps


# --------------------------------------------------------------------------
# input validation
# --------------------------------------------------------------------------
def _as_finite_array(x, name):
    """Return ``x`` as a float array, raising if it holds NaN or inf (or is
    not an array of reals: strings, booleans, None, complex)."""
    arr = real_array(x, name)
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        idx = tuple(int(i) for i in bad)
        raise ValueError(
            f"{name} must be finite; {name}[{', '.join(map(str, idx))}]="
            f"{arr[idx]!r} (allowed: finite real numbers)"
        )
    return arr


def _check_gain(value, name, lo, hi, *, lo_open, hi_open, hint=""):
    """Validate a scalar or array gain against ``lo``/``hi`` bounds."""
    return check_range(value, name, lo, hi, lo_open=lo_open, hi_open=hi_open,
                       hint=hint)


def _check_c(c):
    return _check_gain(c, "c", 0.0, None, lo_open=True, hi_open=True)


def _check_c_tau(c_tau):
    return _check_gain(
        c_tau, "c_tau", 0.0, 1.0, lo_open=False, hi_open=False,
        hint=(
            "; for c_tau > 1 swap the preferred and non-preferred directions "
            "and use 1/c_tau (section II.B of the paper)"
        ),
    )


def _check_k_d(k_d):
    return _check_gain(k_d, "k_d", 0.0, 1.0, lo_open=False, hi_open=True)


def _as_direction_matrix(D, m=None, name="D"):
    """Return ``D`` as an array of shape ``(..., m, n)``."""
    D = _as_finite_array(D, name)
    if D.ndim == 0:
        raise ValueError(
            f"{name} must have shape (m,) or (..., m, n); got a scalar {D!r}"
        )
    shape0 = D.shape
    if D.ndim == 1:
        D = D[:, None]
    if D.shape[-2] == 0:
        raise ValueError(
            f"{name} has shape {shape0}: it needs at least one row (the "
            f"task-space dimension m >= 1)"
        )
    if m is not None and D.shape[-2] != m:
        raise ValueError(
            f"{name} has shape {D.shape} but f has {m} components: the rows "
            f"of {name} must match f (a batch of single directions is passed "
            f"as {name}[..., None])"
        )
    return D


def _default_rtol(m, n):
    return max(m, n) * _EPS


# --------------------------------------------------------------------------
# projections, eqs. (4) and (5)
# --------------------------------------------------------------------------
def span(D, *, rtol=None):
    """Projection onto the column space of ``D``, eq. (4).

    ``[D] = D (D'D)^+ D'``, computed from the SVD of ``D`` so that
    rank-deficient ``D`` and ``D = 0`` are handled (pseudo-inverse).

    Parameters
    ----------
    D : array_like, shape (m,) or (..., m, n)
        Preferred directions as columns (any unit; the projection is
        invariant to the scaling of ``D``).  A 1-D array is one direction.
    rtol : float, optional
        Relative rank tolerance: singular values ``<= rtol * s_max`` count as
        zero.  Default ``max(m, n) * eps``.

    Returns
    -------
    P : ndarray, shape (..., m, m)
        Symmetric idempotent projection matrix (dimensionless).

    Raises
    ------
    ValueError
        If ``D`` is not finite, is a scalar, or ``rtol`` is negative.

    Examples
    --------
    >>> import numpy as np
    >>> span([1.0, 0.0])
    array([[1., 0.],
           [0., 0.]])
    >>> float(span(np.zeros((3, 2))).sum())
    0.0
    """
    D = _as_direction_matrix(D)
    m, n = D.shape[-2:]
    if rtol is None:
        rtol = _default_rtol(m, n)
    else:
        rtol = float(check_range(rtol, "rtol", 0.0, None, lo_open=False,
                                 hi_open=True))
    if n == 1:
        d = _unit(D[..., 0])
        return np.einsum("...i,...j->...ij", d, d)
    U, s, _ = np.linalg.svd(D, full_matrices=False)
    keep = s > rtol * s[..., :1]
    Ur = U * keep[..., None, :]
    return Ur @ np.swapaxes(Ur, -1, -2)


def kernel(D, *, rtol=None):
    """Projection onto the orthogonal complement of ``D``, eq. (5).

    ``<D> = I - [D]``; see :func:`span` for the parameters.

    Returns
    -------
    Q : ndarray, shape (..., m, m)
        Symmetric idempotent projection matrix (dimensionless).

    Examples
    --------
    >>> kernel([1.0, 0.0])
    array([[0., 0.],
           [0., 1.]])
    """
    P = span(D, rtol=rtol)
    return np.eye(P.shape[-1]) - P


def _unit(d):
    """Unit vectors along ``d`` (shape (..., m)); zero rows stay zero.

    Scaled by the largest entry first so that tiny (even subnormal) and huge
    directions normalise without underflow or overflow.
    """
    amax = np.max(np.abs(d), axis=-1, keepdims=True)
    ds = np.divide(d, amax, out=np.zeros_like(d), where=amax > 0)
    nrm = np.linalg.norm(ds, axis=-1, keepdims=True)
    return np.divide(ds, nrm, out=np.zeros_like(ds), where=nrm > 0)


def _project_span(D, x, rtol=None):
    """``[D] x`` without forming the projector for a single direction."""
    if D.shape[-1] == 1:
        d = _unit(D[..., 0])
        return d * np.einsum("...i,...i->...", d, x)[..., None]
    P = span(D, rtol=rtol)
    return np.einsum("...ij,...j->...i", P, x)


def _project_vector(g, x, zero):
    """``[g] x`` for single directions ``g`` (shape (..., m)); zero where
    ``zero`` is true."""
    d = _unit(g) * ~zero[..., None]
    return d * np.einsum("...i,...i->...", d, x)[..., None]


def _prepare(f, D, u, need_u, **gains):
    """Validated ``f, D, u``; the batch shapes of ``f``, ``D``, ``u`` and the
    ``gains`` arrays must broadcast (the message names each with its batch
    shape: the last axis of ``f`` and ``u``, the last two of ``D``, are the
    vector axes)."""
    f = _as_finite_array(f, "f")
    if f.ndim == 0:
        raise ValueError(f"f must have shape (..., m); got a scalar {f!r}")
    m = f.shape[-1]
    D = _as_direction_matrix(D, m)
    if need_u:
        u = _as_finite_array(u, "u")
        if u.ndim == 0 or u.shape[-1] != m:
            raise ValueError(
                f"u has shape {u.shape} but f has {m} components: u must have "
                f"shape (..., {m})"
            )
    shapes = {"f": f.shape[:-1], "D": D.shape[:-2]}
    if need_u:
        shapes["u"] = u.shape[:-1]
    shapes.update({k: v.shape for k, v in gains.items()})
    broadcast_shapes_named(**shapes)
    return f, D, u


def _direction_g(f, D, u, k_d):
    """Eq. (11) on validated arrays; returns ``(D_g, is_zero)``."""
    k = np.asarray(k_d, dtype=float)[..., None]
    fD = _project_span(D, f)
    uK = u - _project_span(D, u)  # <D> u
    fn = np.linalg.norm(f, axis=-1, keepdims=True)
    g = (1.0 - k) * fD + k * fn * uK  # eq. (11)
    m = f.shape[-1]
    scale = fn * ((1.0 - k) + k * np.linalg.norm(u, axis=-1, keepdims=True))
    zero = np.linalg.norm(g, axis=-1) <= (m * _EPS * scale)[..., 0]
    return g, zero


# --------------------------------------------------------------------------
# single-direction fast path, on components
# --------------------------------------------------------------------------
# The simulator (models/simulate/) evaluates eq. (8) once per servo tick
# for a whole batch; fixture_velocity's validation and einsum calls cost far
# more than the arithmetic there.  These private helpers perform exactly the
# operations of the single-direction branch of fixture_velocity (the same
# products and sums in the same order, so the results are bitwise equal) on
# "component-first" arrays of shape (m, ...) whose batch axes are already
# broadcast together: fixture_velocity itself calls them, and the simulator
# calls them directly on arrays it has validated once.
def _dot_c(a, b):
    """``a . b`` over axis 0, bitwise as ``np.einsum('...i,...i->...')`` of
    the component-last arrays: explicit left to right for one or two
    components (einsum's order there), einsum itself for more (its
    summation order then differs from left to right)."""
    m = len(a)
    if m > 2:
        return np.einsum("...i,...i->...", _last(a), _last(b))
    p = a * b
    if m == 1:
        return p[0]
    if p.ndim == 1:
        return p[0] + p[1]
    return np.add(p[0], p[1], out=p[0])


def _last(a):
    """The component-last C-ordered copy of a component-first array: the
    array ``np.stack(list(a), -1)`` builds (same shape, values and layout,
    so einsum sums it in the same order), at a quarter of its cost for
    ``(m, B)`` (the simulator's 3-vectors)."""
    a = np.asarray(a)
    if a.ndim == 2:
        return a.T.copy()
    if a.ndim == 1:     # moveaxis of one axis is the array itself (14 us less)
        return np.ascontiguousarray(a)
    return np.ascontiguousarray(np.moveaxis(a, 0, -1))


def _norm_c(a):
    """Euclidean norm over axis 0, bitwise as ``np.linalg.norm(., axis=-1)``
    of the component-last array (squares summed left to right below 8
    components)."""
    m = len(a)
    if m >= 8:
        return np.linalg.norm(_last(a), axis=-1)
    p = a * a
    if p.ndim == 1:
        s = p[0]
        for i in range(1, m):
            s = s + p[i]
        return np.sqrt(s)
    s = p[0]
    for i in range(1, m):
        np.add(s, p[i], out=s)
    return np.sqrt(s, out=s)


def _guarded_div(d, den):
    """``d / den`` where ``den > 0``, 0 elsewhere (``d`` component-first)."""
    pos = den > 0
    if pos.all():
        return d / den
    return np.divide(d, den, out=np.zeros(np.broadcast(d, den).shape),
                     where=pos)


def _unit_c(d):
    """:func:`_unit` on a component-first array (the same operations)."""
    ad = np.abs(d)
    amax = ad[0]
    for i in range(1, len(d)):
        amax = np.maximum(amax, ad[i])
    ds = _guarded_div(d, amax)
    nrm = _norm_c(ds)
    if ds.ndim > 1 and (nrm > 0).all():
        return np.divide(ds, nrm, out=ds)
    return _guarded_div(ds, nrm)


def _frame_terms(d, u, k_d):
    """Force-independent terms of eq. (11) for one direction ``d``:
    ``(unit d, <d> u, 1 - k_d, (1 - k_d) + k_d ||u||)`` (component-first)."""
    du = _unit_c(d)
    uK = u - du * _dot_c(du, u)  # <d> u
    k1 = 1.0 - k_d
    return du, uK, k1, k1 + k_d * _norm_c(u)


def _velocity_single(f, d, c, c_tau, k_d, terms=None):
    """Eq. (8) for one direction ``d`` on component-first arrays.

    ``f`` and ``d`` have shape ``(m, ...)`` with equal batch axes;
    ``terms = _frame_terms(d, u, k_d)`` selects the closed-loop direction of
    eq. (11), ``None`` the open loop.  Gains broadcast with the batch axes.
    Returns the velocity, shape ``(m, ...)``.  (Temporaries are updated in
    place; the operations and their order are those of the einsum form.)
    """
    du = _unit_c(d) if terms is None else terms[0]
    fD = du * _dot_c(du, f)  # [d] f
    if terms is not None:
        uK, k1, kb = terms[1], terms[2], terms[3]
        fn = _norm_c(f)
        g = k1 * fD
        g += (k_d * fn) * uK  # eq. (11)
        zero = _norm_c(g) <= (len(f) * _EPS) * (fn * kb)
        gu = _unit_c(g)
        if zero.any():
            gu = gu * ~zero
        fD = np.multiply(gu, _dot_c(gu, f), out=gu)  # [D_g] f
    v = f - fD
    v *= c_tau
    v += fD
    v *= c
    return v  # eq. (8)


def closed_loop_direction(f, D, u, *, k_d):
    """Closed-loop preferred direction ``D_g``, eq. (11).

    ``D_g = (1 - k_d) [D] f + k_d ||f|| <D> u``.

    Parameters
    ----------
    f : array_like, shape (..., m)
        Applied force or wrench (N, or N m for torques).
    D : array_like, shape (m,) or (..., m, n)
        Preferred directions of the open-loop fixture.
    u : array_like, shape (..., m)
        Signed error from the tool to the reference (m, rad, or the error
        unit in use; eq. (11) mixes force and force times error unit).
    k_d : float or array_like
        Closed-loop gain in ``[0, 1)``, broadcast over the batch axes.

    Returns
    -------
    D_g : ndarray, shape (..., m)
        The new preferred direction (force units, N).

    Raises
    ------
    ValueError
        For non-finite input, mismatched shapes, or ``k_d`` outside ``[0, 1)``.

    Examples
    --------
    >>> closed_loop_direction([2.0, 0.0], [1.0, 0.0], [0.0, -0.5], k_d=0.5)
    array([ 1. , -0.5])
    """
    k_d = _check_k_d(k_d)
    f, D, u = _prepare(f, D, u, need_u=True, k_d=k_d)
    g, _ = _direction_g(f, D, u, k_d)
    return g


def fixture_velocity(f, D, u=None, *, c, c_tau, k_d=0.0):
    """Admittance velocity of the guidance virtual fixture, eq. (8).

    Open loop (``u is None`` or ``k_d == 0``): ``v = c([D] + c_tau <D>) f``.
    Closed loop: the same with ``D`` replaced by ``D_g`` of eq. (11).

    Parameters
    ----------
    f : array_like, shape (..., m)
        Applied force (N) or torque (N m).
    D : array_like, shape (m,) or (..., m, n)
        Preferred directions (columns).
    u : array_like, shape (..., m), optional
        Signed error to the reference (m or rad, or the error unit in use).
    c : float or array_like
        Admittance gain ``c > 0`` (m/(N s), or rad/(N m s) for rotations).
    c_tau : float or array_like
        Non-preferred compliance ratio in ``[0, 1]`` (dimensionless).
        ``c_tau = 0`` is a hard fixture, ``c_tau = 1`` isotropic admittance.
    k_d : float or array_like, optional
        Closed-loop gain in ``[0, 1)`` (dimensionless), default 0.

    Returns
    -------
    v : ndarray, shape (..., m)
        Commanded velocity (m/s, or rad/s).  ``v = 0`` wherever ``f = 0``.

    Raises
    ------
    ValueError
        If ``c <= 0``, ``c_tau`` is outside ``[0, 1]``, ``k_d`` is outside
        ``[0, 1)``, an input is not finite, or shapes do not match.
    TypeError
        For unknown keyword arguments.

    Examples
    --------
    A perfect user pushing along a straight path with the tool 1 mm off it:

    >>> v = fixture_velocity([2.0, 0.0], [1.0, 0.0], [0.0, -1e-3],
    ...                      c=0.004, c_tau=0.3, k_d=0.5)
    >>> print(f"{v[0]:.6f} {v[1] * 1e6:.3f} um/s")
    0.008000 -5.600 um/s
    """
    c = _check_c(c)
    c_tau = _check_c_tau(c_tau)
    k_d = _check_k_d(k_d)
    closed = u is not None
    f, D, u = _prepare(f, D, u, need_u=closed, c=c, c_tau=c_tau, k_d=k_d)
    if D.shape[-1] == 1:
        # one direction: component form (same operations, see _velocity_single)
        m = f.shape[-1]
        bs = np.broadcast_shapes(f.shape[:-1], D.shape[:-2],
                                 u.shape[:-1] if closed else (), c.shape,
                                 c_tau.shape, k_d.shape)

        def comp(x):
            if not bs:      # one vector: moveaxis of one axis is the view itself
                return np.broadcast_to(x, (m,))
            return np.moveaxis(np.broadcast_to(x, bs + (m,)), -1, 0)

        fc = comp(f)
        dc = comp(D[..., 0])
        terms = _frame_terms(dc, comp(u), k_d) if closed else None
        v = _velocity_single(fc, dc, c, c_tau, k_d, terms)
        return np.ascontiguousarray(v if not bs else np.moveaxis(v, 0, -1))
    ct = c_tau[..., None]
    cc = c[..., None]
    if not closed:
        fD = _project_span(D, f)
        return cc * (fD + ct * (f - fD))  # eq. (8)
    g, zero = _direction_g(f, D, u, k_d)
    fD = _project_vector(g, f, zero)
    return cc * (fD + ct * (f - fD))  # eq. (8) with D = D_g


def consistency_residual(D, u):
    """Norm of ``[D] u``: zero when the pair meets ``[D]u = 0`` (section III).

    The paper's sufficient condition for its rule 3 (``<D>u = 0`` iff
    ``u = 0``) is ``[D] u = 0`` for every pair ``(D(t), u(t))``.

    Parameters
    ----------
    D : array_like, shape (m,) or (..., m, n)
        Preferred directions.
    u : array_like, shape (..., m)
        Error vector (any unit).

    Returns
    -------
    r : ndarray, shape (...)
        ``||[D] u||`` in the unit of ``u``.

    Examples
    --------
    >>> float(consistency_residual([1.0, 0.0], [0.0, 3.0]))
    0.0
    """
    u = _as_finite_array(u, "u")
    if u.ndim == 0:
        raise ValueError(f"u must have shape (..., m); got a scalar {u!r}")
    D = _as_direction_matrix(D, u.shape[-1])
    return np.linalg.norm(_project_span(D, u), axis=-1)


def is_consistent(D, u, *, rtol=1e-9, atol=0.0):
    """True where ``[D] u = 0`` holds to ``atol + rtol * ||u||``.

    Parameters
    ----------
    D, u : array_like
        As for :func:`consistency_residual`.
    rtol : float
        Relative tolerance on ``||[D]u|| / ||u||`` (dimensionless).
    atol : float
        Absolute tolerance in the unit of ``u``.

    Returns
    -------
    ok : ndarray of bool, shape (...)

    Examples
    --------
    >>> bool(is_consistent([1.0, 0.0], [0.0, 1.0]))
    True
    >>> bool(is_consistent([1.0, 0.0], [1.0, 1.0]))
    False
    """
    for name, val in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(val, numbers.Real) and np.isfinite(val) and val >= 0):
            raise ValueError(f"{name}={val!r} is outside [0, inf)")
    r = consistency_residual(D, u)
    un = np.linalg.norm(np.asarray(u, dtype=float), axis=-1)
    return r <= atol + rtol * un
