"""A polytope that contains a polynomial matrix family over a box.

:func:`bernstein_polytope`: the family's degree in each parameter found
numerically, its tensor-product Bernstein coefficients as vertices, and for
a non-polynomial family the sampled remainder of the best Bernstein form
(section "From a parameter box to a polytope of plant matrices" of
:mod:`analysis.lmi`); the result is a :class:`BernsteinPolytope`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BernsteinPolytope", "bernstein_polytope", "NotApproximated"]


class NotApproximated(ValueError, RuntimeError):
    """The matrices over a parameter range are not a polynomial family to
    the accepted error: a ValueError naming the parameter and its range
    (over a range a few ulps wide the matrices' variation is their own
    rounding, audit7/audit9), a RuntimeError as before."""


@dataclass(frozen=True)
class BernsteinPolytope:
    """Vertices of a polytope containing ``A(theta)`` for theta in a box.

    Attributes
    ----------
    vertices : numpy.ndarray
        ``(V, n, n)`` Bernstein coefficients (control points); every
        ``A(theta)`` of the box is a convex combination of them, up to
        :attr:`remainder`.
    names : tuple of str
        Parameter names (box axes).
    lower, upper : tuple of float
        Box bounds.
    degrees : tuple of int
        Degree of the Bernstein form in each parameter, found numerically
        (0: ``A`` does not depend on it).
    polynomial : bool
        True when the Bernstein form reproduces ``A`` to rounding level
        (sampled spectral-norm error <= 1e-12 of the largest norm): ``A`` is
        a polynomial of these degrees.  False: the form is an approximation
        (some parameter enters otherwise).
    exact : bool
        True when ``A`` is multi-affine (polynomial, every degree <= 1): the
        vertices are the images of the box corners, members of the family.
    fit_error : float
        Largest spectral-norm error ``||A(theta) - B(theta)||_2`` of the
        Bernstein form ``B`` found on a dense sample of the box.
    remainder : float
        Bound used for ``||A(theta) - B(theta)||_2`` over the box: 0 for a
        polynomial family (the form is exact up to rounding), else
        ``10 * fit_error`` (an estimate from the sample, not a proof).
    scaling : numpy.ndarray or None
        When set (:func:`plant_polytope` with ``balance=True``), the family
        is ``D^-1 A(theta) D`` with ``D = diag(scaling)``, powers of two.
    """

    vertices: np.ndarray
    names: tuple
    lower: tuple
    upper: tuple
    degrees: tuple
    polynomial: bool
    exact: bool
    fit_error: float
    remainder: float
    scaling: np.ndarray | None = None


#: Safety factor on the sampled approximation error of a non-polynomial
#: family (the remainder bound of :class:`BernsteinPolytope`).
_REMAINDER_FACTOR = 10.0


#: Relative (to the largest spectral norm) fit error up to which the
#: Bernstein form counts as exact (rounding of the plant evaluation and of
#: the Bernstein interpolation, degree <= ~13).
_ROUNDING_RTOL = 1e-12


def _lobatto(d):
    """Chebyshev-Lobatto nodes on [0, 1] (d + 1 points; midpoint for d=0)."""
    if d == 0:
        return np.array([0.5])
    t = 0.5 * (1.0 - np.cos(np.pi * np.arange(d + 1) / d))
    t[0], t[-1] = 0.0, 1.0
    return t


def _bernstein_basis(t, d):
    """Matrix ``B[k, i] = C(d, i) t_k^i (1 - t_k)^(d - i)``."""
    t = np.asarray(t, dtype=float)[:, None]
    i = np.arange(d + 1)
    binom = np.array([math.comb(d, k) for k in i], dtype=float)
    return binom * t ** i * (1.0 - t) ** (d - i)


def _apply_along(tensor, matrix, axis):
    """Multiply ``tensor`` by ``matrix`` along ``axis``."""
    moved = np.moveaxis(tensor, axis, 0)
    out = np.tensordot(matrix, moved, axes=(1, 0))
    return np.moveaxis(out, 0, axis)


def _bernstein_eval(coef, degrees, t):
    """Tensor Bernstein form at points ``t`` (M, p) in [0, 1]^p: (M, n, n)."""
    p = len(degrees)
    out = []
    for m in range(t.shape[0]):
        w = coef
        for j in range(p):  # contract the leading parameter axis each time
            w = np.tensordot(_bernstein_basis(t[m, j:j + 1], degrees[j])[0],
                             w, axes=(0, 0))
        out.append(w)
    return np.asarray(out)


def bernstein_polytope(fun, names, lower, upper, *, max_degree=2,
                       rtol=1e-8, approx_rtol=1e-4, n_sample=256, seed=0,
                       degrees=None):
    """Polytope containing a matrix family over a box (Bernstein form).

    Parameters
    ----------
    fun : callable
        ``fun(theta)`` with ``theta`` of shape ``(M, p)`` (parameter values,
        one row per point) returns the matrices ``(M, n, n)``.
    names : sequence of str
        The ``p`` parameter names.
    lower, upper : sequence of float
        Box bounds, ``lower <= upper`` (equal bounds: a fixed parameter).
    max_degree : int, optional
        Largest degree tried in each parameter.
    rtol : float, optional
        Relative tolerance (to the largest entry) under which a fit of
        degree ``d`` counts as exact: the family is polynomial.
    approx_rtol : float, optional
        Largest relative fit error accepted for a non-polynomial parameter
        (then the best degree up to ``max_degree`` is used and the family
        gets a :attr:`~BernsteinPolytope.remainder`).
    n_sample : int, optional
        Random points (plus the box corners) on which the final form is
        compared with ``fun``.
    seed : int, optional
        Seed of the test points (``numpy.random.default_rng``).
    degrees : sequence of int, optional
        The family's degree in each parameter, as known to the caller (a
        family polynomial of these degrees by construction): no degree
        search; the form must still reproduce ``fun`` on the sample (else
        RuntimeError).  Without it the degrees are *found from samples*: a
        family that departs from a polynomial only between the sample
        points is taken for one (:func:`analysis.loops.certify_family`
        says so).

    Returns
    -------
    BernsteinPolytope
        Vertices, degrees, the measured fit error and the remainder bound.

    Raises
    ------
    ValueError
        For inconsistent bounds.
    NotApproximated
        (a ValueError and a RuntimeError) If no degree up to ``max_degree``
        fits a parameter to ``approx_rtol``.

    Examples
    --------
    ``A = [[theta^2]]`` on ``[0, 1]``: Bernstein coefficients 0, 0, 1.

    >>> import numpy as np
    >>> poly = bernstein_polytope(lambda th: th[:, :1, None] ** 2, ["x"],
    ...                           [0.0], [1.0])
    >>> poly.degrees, poly.exact, poly.vertices.ravel().round(12).tolist()
    ((2,), False, [0.0, 0.0, 1.0])
    """
    names = tuple(names)
    lo = np.asarray(lower, dtype=float).ravel()
    hi = np.asarray(upper, dtype=float).ravel()
    p = len(names)
    if lo.shape != (p,) or hi.shape != (p,):
        raise ValueError(
            f"lower and upper must have {p} entries (one per name); got "
            f"{lo.shape} and {hi.shape}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("box bounds must be finite")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"{names[k]} range ({lo[k]:g}, {hi[k]:g}) has lower > upper"
        )
    width = hi - lo

    def evaluate(t):  # t (M, p) in [0, 1]^p
        return np.asarray(fun(lo + t * width), dtype=float)

    rng = np.random.default_rng(seed)
    declared = degrees is not None
    if declared:
        degrees = [int(d) for d in degrees]
        if len(degrees) != p or any(d < 0 for d in degrees):
            raise ValueError(f"degrees={degrees!r} must give {p} integers >= 0 (one per name)")
        degrees = [d if width[j] > 0.0 else 0 for j, d in enumerate(degrees)]
    polynomial = True
    if not declared:
        degrees = []
    for j in range(p if not declared else 0):
        if width[j] == 0.0:
            degrees.append(0)
            continue
        others = [k for k in range(p) if k != j]
        base = [np.full(p, 0.5)]
        for corner in itertools.product((0.0, 1.0), repeat=len(others)):
            b = np.full(p, 0.5)
            b[others] = corner
            base.append(b)
        base = np.asarray(base)
        errors = []
        for d in range(0, max_degree + 1):
            nodes = _lobatto(d)
            tests = rng.uniform(0.02, 0.98, size=3)
            ts = np.concatenate([nodes, tests])
            pts = np.repeat(base, ts.size, axis=0)
            pts[:, j] = np.tile(ts, base.shape[0])
            vals = evaluate(pts).reshape(base.shape[0], ts.size, -1)
            scale = max(float(np.max(np.abs(vals))), np.finfo(float).tiny)
            coef = np.linalg.solve(_bernstein_basis(nodes, d),
                                   np.moveaxis(vals[:, : d + 1], 1, 0)
                                   .reshape(d + 1, -1))
            pred = (_bernstein_basis(tests, d) @ coef).reshape(
                tests.size, base.shape[0], -1)
            err = np.max(np.abs(pred - np.moveaxis(vals[:, d + 1:], 1, 0)))
            errors.append(err / scale)
            if errors[-1] <= rtol:
                break
        if errors[-1] <= rtol:
            degrees.append(len(errors) - 1)
            continue
        best = int(np.argmin(errors))
        if errors[best] > approx_rtol:
            raise NotApproximated(
                f"{names[j]} in [{float(lo[j])!r}, {float(hi[j])!r}]: the matrix is not approximated by "
                f"a polynomial of degree <= {max_degree} in {names[j]} over that range "
                f"(best relative error {errors[best]:.3g} > {approx_rtol:g}; relative width "
                f"of the range {float(width[j]) / max(abs(float(lo[j])), abs(float(hi[j])), 1e-300):.2g}"
                f"): where the range is a few ulps wide the variation is the matrices' "
                f"rounding; allowed: a range over which the matrices vary smoothly "
                f"beyond their rounding, or the point design"
            )
        degrees.append(best)
        polynomial = False
    grids = [_lobatto(d) if width[j] > 0 else np.array([0.0])
             for j, d in enumerate(degrees)]
    mesh = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1)
    values = evaluate(mesh.reshape(-1, p))
    n = values.shape[-1]
    coef = values.reshape(*[g.size for g in grids], n, n)
    for j, d in enumerate(degrees):
        if d >= 2:  # d = 0, 1: Lobatto nodes give an identity basis matrix
            coef = _apply_along(coef, np.linalg.inv(_bernstein_basis(
                grids[j], d)), j)
    vertices = coef.reshape(-1, n, n)
    # compare the tensor Bernstein form with fun on a sample of the box
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=p)))
    tests = np.concatenate([corners.reshape(-1, p),
                            rng.uniform(0.0, 1.0, size=(n_sample, p))])
    truth = evaluate(tests)
    diff = _bernstein_eval(coef, degrees, tests) - truth
    fit = float(np.max(np.linalg.norm(diff, 2, axis=(1, 2)))) if p else 0.0
    scale = max(float(np.max(np.linalg.norm(truth, 2, axis=(1, 2)))),
                np.finfo(float).tiny)
    if polynomial and fit > 10 * rtol * scale:
        raise RuntimeError(
            f"Bernstein form of degrees {tuple(degrees)} misses the matrix "
            f"by {fit / scale:.3g} (relative) at a test point"
            + (" (the declared degrees)" if declared else "")
        )
    # above the rounding level the form is treated as an approximation
    # (whatever the degree search concluded) and its error is carried
    polynomial = polynomial and fit <= _ROUNDING_RTOL * scale
    return BernsteinPolytope(
        vertices=vertices, names=names, lower=tuple(map(float, lo)),
        upper=tuple(map(float, hi)), degrees=tuple(degrees),
        polynomial=polynomial,
        exact=polynomial and all(d <= 1 for d in degrees), fit_error=fit,
        remainder=0.0 if polynomial else _REMAINDER_FACTOR * fit,
    )
