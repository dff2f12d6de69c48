"""The delay-line kernels give the same bits on column-contiguous coefficients.

The first pass (``analysis.polydelay._delay_line_radius``) takes a closed
form's narrow coefficients as they come, column by column (no row-major
copy), with ``T``'s roots stored so too; the shape certificate
(``analysis.polyshape.shape_radius``) makes its rows column-major first.
Their arithmetic is elementwise, so the values must not depend on the layout.

References: the same kernels on row-major copies of the same rows (bitwise),
``x[idx]`` for the gathers, and the radii of ``numpy.linalg.eigvals`` of the
companion matrices (an independent route) for what the kernels accept.  The
cells: random delay lines ``z^45 T(z) + b`` (the README rcm/human structure)
with real and complex roots of ``T``, cells next to ``rho = 1``, and ``T``
with a double root (``t_1^2 = 4 t_2``).
"""

import numpy as np

from analysis import polydelay, polyshape
from analysis.polydelay import _delay_line_radius, _top_roots
from analysis.polyshape import shape_radius
from analysis.polystab import _companion_roots, _take, _take_cols

E = 45
EXPS = np.array([E + 2, E + 1, E, 0])
ND = E + 2
COLS = ND - EXPS


def _bits(a):
    a = np.ascontiguousarray(a)
    return a.view(np.uint8).tobytes() if a.dtype != bool else a.tobytes()


def _same(a, b):
    return a.shape == b.shape and a.dtype == b.dtype and _bits(a) == _bits(b)


def _cells(rng, m):
    """``m`` rows ``(1, t1, t2, b)`` of ``z^45 (z^2 + t1 z + t2) + b``: a third
    each with real roots of ``T``, complex ones, and a double root; ``b``
    of either sign from 1e-7 to 1e-1, a quarter of the rows rescaled so
    that the dominant root has modulus within 1e-6 of 1 (near the
    boundary)."""
    kind = rng.integers(0, 3, m)
    a = rng.uniform(0.3, 1.2, (m, 2)) * rng.choice([-1.0, 1.0], (m, 2))
    w = np.abs(a[:, 0]) * np.exp(1j * rng.uniform(0.05, np.pi - 0.05, m))
    r1 = np.where(kind == 1, w, a[:, 0])
    r2 = np.where(kind == 1, np.conj(w), np.where(kind == 2, a[:, 0], a[:, 1]))
    t1, t2 = np.real(-(r1 + r2)), np.real(r1 * r2)
    t2[kind == 2] = 0.25 * t1[kind == 2] ** 2  # a double root, exactly
    b = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(-7, -1, m)
    cv = np.column_stack([np.ones(m), t1, t2, b])
    # near the boundary: z -> s z scales the coefficient of z^k by s^(k - n)
    # (monic), with s the dominant modulus: rho within 1e-6 of 1
    near = np.flatnonzero(rng.random(m) < 0.15)
    rho = np.abs(_companion_roots(cv[near], COLS, ND)).max(axis=1)
    s = rho * (1.0 + rng.uniform(-1e-6, 1e-6, rho.size))
    cv[near] = cv[near] / s[:, None] ** (ND - EXPS)[None, :]
    return cv


def _eig_check(cv, rho, ok, n=150):
    """Accepted radii within the tolerance of the companion eigenvalues'
    (``n`` of them)."""
    ix = np.flatnonzero(ok)[:n]
    ev = np.abs(_companion_roots(cv[ix], COLS, ND)).max(axis=1)
    np.testing.assert_array_less(np.abs(rho[ix] - ev), 1e-9 * np.maximum(1.0, ev))


def _row_major(monkeypatch):
    """The kernels on row-major arrays throughout (the former layout): the
    shape certificate's rows and ``T``'s roots as row-major arrays."""
    monkeypatch.setattr(polyshape, "_by_columns", np.ascontiguousarray)
    for mod in (polydelay, polyshape):
        monkeypatch.setattr(mod, "_top_roots", lambda tc, dT, columns=False: _top_roots(tc, dT))


def test_take_cols_takes_the_same_elements():
    rng = np.random.default_rng(11)
    base = rng.standard_normal((50, 4))
    F = np.asfortranarray(base)
    Z = np.asfortranarray(base[:, :2] + 1j * base[:, 2:])
    idx = rng.integers(0, 40, 30)
    mask = rng.random(40) < 0.5
    for x in (base, F, F[5:45], Z, Z[3:43], base[:, 1], F[:, :3]):
        for ix in (idx, mask, idx[:0], np.arange(40)):
            got = _take_cols(x, ix)
            ref = x[:40][ix] if ix.dtype == bool else x[ix]
            assert _same(got, ref)
            assert _same(_take(x, ix), ref)
            if x.ndim == 2 and x.shape[1] > 1 and x.strides[0] == x.itemsize and got.shape[0] > 1:
                assert got.strides[0] == got.itemsize  # columns stay contiguous


def test_top_roots_by_columns_are_the_row_major_roots():
    rng = np.random.default_rng(12)
    cv = _cells(rng, 2000)
    tc = cv[:, :3]
    specials = tc.copy()
    k = rng.choice(specials.size, 300, replace=False)
    specials.reshape(-1)[k] = rng.choice([0.0, -0.0, np.inf, -np.inf, np.nan], k.size)
    specials[:, 0] = 1.0
    for block in (tc, tc[:700], specials, np.asfortranarray(tc)):
        real = block[block[:, 1] ** 2 >= 4 * block[:, 2]]
        cplx = block[block[:, 1] ** 2 < 4 * block[:, 2]]
        for b in (block, real, cplx):  # mixed, all real, all complex rows
            got, ref = _top_roots(b, 2, columns=True), _top_roots(b, 2)
            assert _same(np.ascontiguousarray(got), ref)
            assert got.strides[0] == got.itemsize


def test_first_pass_on_columns_equals_the_row_major_pass(monkeypatch):
    rng = np.random.default_rng(13)
    cv = _cells(rng, 1500)
    big = np.asfortranarray(np.concatenate([cv, cv[::-1]]))
    got = [_delay_line_radius(np.asfortranarray(cv), EXPS, ND, 1e-15),
           _delay_line_radius(big[:1500], EXPS, ND, 1e-15),  # a row slice
           _delay_line_radius(big[:1500], EXPS, ND, 1e-15, details=False)]  # the map's call
    _row_major(monkeypatch)
    ref = _delay_line_radius(np.ascontiguousarray(cv), EXPS, ND, 1e-15)
    assert len(got[2]) == 3
    got[2] = (got[2][0], got[2][1](), got[2][2])  # (its roots on demand)
    for g in got:
        for a, b in zip(g, ref):
            assert _same(a, b)
    rho, _, ok = ref[:3]
    assert ok.sum() > 200
    _eig_check(cv, rho, ok)


def test_shape_certificate_on_columns_equals_the_row_major_one(monkeypatch):
    rng = np.random.default_rng(14)
    cv = _cells(rng, 2500)
    # the ring's cells: those the first pass leaves (the tail dominant)
    cv = cv[~_delay_line_radius(cv, EXPS, ND, 1e-15)[2]]
    got = shape_radius(cv, EXPS, ND, 1e-15)
    _row_major(monkeypatch)
    ref = shape_radius(cv, EXPS, ND, 1e-15)
    for a, b in zip(got, ref):
        assert _same(a, b)
    rho, _, ok = got
    assert ok.sum() > 100
    _eig_check(cv, rho, ok)
