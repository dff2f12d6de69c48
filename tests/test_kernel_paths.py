"""Code paths added to the polynomial kernels for speed (issue 12), against
the computations they replace.

* The closed forms' narrow output (only the columns that have a term,
  ``symbolic.plants._structure_from(..., narrow=True)``) against the dense
  closed form (tested against ``det(zI - A)`` in test_symbolic): the same
  values bitwise, every other coefficient exactly 0; and
  ``analysis.polyradius._Rows`` indexed as the routes index it against the
  dense array.
* The ring count's in-place kernels (``analysis.polyring._ring_level1``,
  ``_arc_lipschitz``, ``_arc_bounds``) against their former expressions,
  written out here: bitwise equal.
* The ring count's split arcs, first in ``_RING_SPLIT_FIRST`` sub-arcs:
  every count it accepts equals the companion-eigenvalue count of random
  delay lines on circles next to a root of the top part, and it accepts
  every row the direct 16-fold split accepts.
"""

import numpy as np
import pytest

from analysis import polyring
from analysis.polyradius import _Rows
from analysis.polystab import _U, _companion_roots
from models.params import paper_design
from symbolic.plants import _structure_coefficients


@pytest.mark.parametrize("task,user,extra", [
    ("rcm", "human", {}),
    ("path", "human", {}),
    ("path", "human", dict(arm_mass=1.0, arm_damping=5.0, arm_stiffness=200.0)),
    ("rcm", "human", dict(sensor_period=1 / 30.0, sensor_latency=0.0)),
    ("path", "perfect", dict(servo_delay=2 / 300, sensor_period=1 / 100,
                             sensor_latency=1 / 100)),
])
def test_narrow_closed_form_equals_the_dense_one(task, user, extra):
    rng = np.random.default_rng(3)
    p = dict(paper_design(task, user), **extra)
    p["force"] = rng.uniform(0.2, 3.0, (6, 4))
    p["k_d"] = rng.uniform(0.0, 0.9, (6, 1))
    for bound in (False, True):
        co, rel = _structure_coefficients(task, user, bound=bound, **p)
        (cols, vals, width), rv = _structure_coefficients(task, user, bound=bound,
                                                          narrow=True, **p)
        assert width == co.shape[-1] and vals.shape == co.shape[:-1] + (cols.size,)
        np.testing.assert_array_equal(vals, co[..., cols])
        assert not np.any(np.delete(co, cols, axis=-1))  # exact zeros elsewhere
        assert cols[0] == 0 and cols.size < width or task == "path" and user == "perfect"
        if rel is None:
            assert rv is None
        else:
            np.testing.assert_array_equal(rv, rel[..., cols])
            assert not np.any(np.delete(rel, cols, axis=-1))


def test_rows_index_as_the_dense_array():
    rng = np.random.default_rng(0)
    width, cols = 12, np.array([0, 1, 3, 11])
    vals = rng.standard_normal((7, cols.size))
    dense = np.zeros((7, width))
    dense[:, cols] = vals
    r = _Rows(cols, vals, width)
    assert r.shape == dense.shape and r.nbytes == vals.nbytes
    assert r[:, cols] is vals  # every column with a term: no copy
    for c in ([1, 3], [0, 2, 11], [5, 6], np.array([11, 0])):
        np.testing.assert_array_equal(r[:, c], dense[:, c])
    for j in range(width):
        np.testing.assert_array_equal(r[:, j], dense[:, j])
    np.testing.assert_array_equal(r[np.intp(4)], dense[4])
    sub = r[2:5]
    np.testing.assert_array_equal(sub[:, [1, 2, 3]], dense[2:5, [1, 2, 3]])
    with pytest.raises(TypeError):
        r[1:3, 2]


def test_take_rows_of_grid_column_rows_equals_the_dense_rows():
    # the closed forms' narrow rows of a grid are columns (strides (8, cells
    # 8)), seen as rows (polyradius._gather): the rows taken, against the
    # dense array's rows indexed by numpy (C-ordered, the same values)
    from analysis.polyradius import _take_rows

    rng = np.random.default_rng(1)
    width, cols = 5, np.array([0, 1, 2, 4])
    grid = rng.standard_normal((cols.size, 9, 7))
    grid[1, 2, 3] = -0.0
    vals = np.moveaxis(grid, 0, -1).reshape(-1, cols.size)
    assert not vals.flags.c_contiguous
    dense = np.zeros((63, width))
    dense[:, cols] = vals
    for idx in (np.array([0, 7, 17, 62]), np.arange(63), np.array([5]),
                np.zeros(0, dtype=np.int64), np.array([62, 3, 3])):
        got = _take_rows(_Rows(cols, np.broadcast_to(vals, vals.shape), width), idx)
        assert got.vals.flags.c_contiguous and got.shape == (idx.size, width)
        np.testing.assert_array_equal(got.vals, dense[idx][:, cols])
        assert np.array_equal(np.signbit(got.vals), np.signbit(dense[idx][:, cols]))
    one = _take_rows(_Rows(cols, np.broadcast_to(vals[4], (63, cols.size)), width),
                     np.array([0, 40]))  # an all-scalar group: one row for all
    np.testing.assert_array_equal(one.vals, dense[[4, 4]][:, cols])


def _lines(rng, m, e):
    """``z^e T + b`` with T's largest root within 0.5-5 % outside or inside
    a circle R (the arcs next to it are split), companion roots."""
    nd = e + 2
    rho = rng.uniform(0.9, 1.1, m)
    sgn = rng.choice([-1.0, 1.0], m)
    r2 = rng.uniform(-0.5, 0.5, m)
    tc = np.stack([np.ones(m), -(sgn * rho + r2), sgn * rho * r2], axis=1)
    b = rng.choice([-1.0, 1.0], m) * 10.0 ** rng.uniform(-4, -1, m)
    cv = np.concatenate([tc, b[:, None]], axis=1)
    exps = np.array([nd, nd - 1, nd - 2, 0])
    roots = _companion_roots(cv, nd - exps, nd)
    R = rho * (1.0 + rng.choice([-1.0, 1.0], m) * rng.uniform(0.005, 0.05, m))
    return cv, exps, nd, R, roots


def test_split_arcs_first_coarse_then_fine(monkeypatch):
    # reference: the number of companion roots inside R (rows whose nearest
    # root modulus is within 1e-7 of R are left out: no count is expected)
    rng = np.random.default_rng(7)
    cv, exps, nd, R, roots = _lines(rng, 600, 30)
    inside = (np.abs(roots) < R[:, None]).sum(axis=1)
    clear = np.abs(np.abs(roots) - R[:, None]).min(axis=1) > 1e-7 * R
    seen = []
    real = polyring._split_arcs
    monkeypatch.setattr(polyring, "_split_arcs",
                        lambda *a: seen.append(a[-1]) or real(*a))
    count, ok = polyring._ring_count(cv, exps, nd, R, 0.0)
    assert 4 in seen  # the coarse split ran
    assert ok.sum() > 300
    np.testing.assert_array_equal(count[ok & clear], inside[ok & clear])
    # the direct 16-fold split (the former code path): no row it accepts is refused
    monkeypatch.setattr(polyring, "_RING_SPLIT_FIRST", polyring._RING_SPLIT)
    c16, ok16 = polyring._ring_count(cv, exps, nd, R, 0.0)
    assert not np.any(ok16 & ~ok)
    np.testing.assert_array_equal(count[ok16], c16[ok16])


def _old_level1(P, K):
    th = 2.0 * np.pi / K * np.arange(K + 1)
    cs, sn = np.cos(th)[None, :], np.sin(th)[None, :]
    R = P["R"][:, None]
    R2 = R * R
    prod, allow, dist = 1.0, 0.0, []
    cs[0, K], sn[0, K] = 1.0, 0.0
    for i in range(P["dT"]):
        ri = P["r"][:, i]
        x, y = ri.real[:, None], ri.imag[:, None]
        a2 = R2 + (x * x + y * y)
        q = np.maximum(a2 - 2.0 * R * (x * cs + y * sn), 0.0)
        di = np.sqrt(q)
        dist.append(di)
        prod = prod * q
        dd = P["d"][:, i, None]
        allow = allow + dd / (di - dd) + 8.0 * _U * a2 / q
    lam = (P["elr"] - P["lb"])[:, None] + 0.5 * np.log(prod)
    allow = np.where(np.isfinite(allow) & (allow >= 0), allow, np.inf)
    return lam, allow + 1e-14 * np.abs(lam), dist


def _old_lipschitz(P, ci, dist0, dist1, h):
    R = P["R"][ci]
    lip = m2 = 0.0
    for i in range(P["dT"]):
        near = 0.5 * (dist0[i] + dist1[i] - R * h) - P["d"][ci][..., i]
        q = np.where(near > 0, R / near, np.inf)
        lip = lip + q
        m2 = m2 + q + q * q
    return lip, m2


def _old_bounds(lam0, lam1, lip, m2, h):
    mid = 0.5 * (lam0 + lam1)
    c = 0.125 * m2 * h * h
    lo = np.maximum(mid - 0.5 * lip * h, np.minimum(lam0, lam1) - c)
    hi = np.minimum(mid + 0.5 * lip * h, np.maximum(lam0, lam1) + c)
    return lo, hi


def test_in_place_ring_kernels_equal_their_former_expressions():
    rng = np.random.default_rng(11)
    m, K, dT = 300, 64, 2
    r = rng.uniform(0.3, 1.5, (m, dT)) * np.exp(1j * rng.uniform(-3, 3, (m, dT)))
    r[: m // 3, 1] = r[: m // 3, 1].real  # real roots too
    P = dict(R=rng.uniform(0.5, 1.6, m), r=r, d=10.0 ** rng.uniform(-14, -2, (m, dT)),
             elr=rng.standard_normal(m), lb=rng.standard_normal(m), dT=dT)
    P["R"][:5] = np.abs(r[:5, 0])  # a root on the circle: zero distances
    new, old = polyring._ring_level1(P, K), _old_level1(P, K)
    for a, b in zip(new[:2], old[:2]):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(new[2], old[2]):
        np.testing.assert_array_equal(a, b)
    dist = old[2]
    h = 2.0 * np.pi / K
    rows = np.arange(m)[:, None]
    args = (P, rows, [x[:, :-1] for x in dist], [x[:, 1:] for x in dist], h)
    lip, m2 = polyring._arc_lipschitz(*args)
    lip0, m20 = _old_lipschitz(*args)
    np.testing.assert_array_equal(lip, lip0)
    np.testing.assert_array_equal(m2, m20)
    lam = old[0]
    lo, hi = polyring._arc_bounds(lam[:, :-1], lam[:, 1:], lip, m2, h)
    lo0, hi0 = _old_bounds(lam[:, :-1], lam[:, 1:], lip0, m20, h)
    np.testing.assert_array_equal(lo, lo0)
    np.testing.assert_array_equal(hi, hi0)


def _former_sparse_horner(z, cs, exps):
    """``analysis.polystab._sparse_horner`` before its in-place updates
    (kernel4), written out: the reference of the next test."""
    acc = accd = None
    for j in range(1, len(exps)):
        g = int(exps[j - 1] - exps[j])
        c = cs[j]
        if acc is None:
            if g == 1:
                acc = z + c
            else:
                accd = g * z ** (g - 1)
                acc = z ** (g - 1) * z + c
            continue
        if g == 1:
            accd = (z if accd is None else accd * z) + acc
            acc = acc * z + c
        else:
            zg1, zg = z ** (g - 1), z ** g
            accd = (zg if accd is None else accd * zg) + g * (acc * zg1)
            acc = acc * zg + c
    return acc, (np.ones_like(acc) if accd is None else accd)


@pytest.mark.parametrize("exps", [(9, 8, 5, 4, 1, 0), (6, 3, 2, 0), (3, 2, 1, 0)])
def test_in_place_sparse_horner_equals_its_former_expression(exps):
    # the in-place path (complex z, complex or float columns; real z with
    # real columns) and the fallback (mixed dtypes) against the written-out
    # former expressions: bitwise.  Powers by squaring in the kernel, by
    # ``**`` here: the reference takes the kernel's own powers (_ipow is
    # unchanged), so only the accumulator updates are compared.
    from analysis import polystab
    rng = np.random.default_rng(5)
    m = 257
    z = rng.standard_normal(m) + 1j * rng.standard_normal(m)
    cols = [1.0] + [(rng.standard_normal(m) + 0j) if j % 2 else float(rng.standard_normal())
                    for j in range(1, len(exps))]
    real_cols = [abs(c) if isinstance(c, float) else np.abs(c) for c in cols]
    cases = [(z, cols), (np.abs(z), real_cols), (z, real_cols)]  # last: mixed, not in place
    orig_pow = np.ndarray.__pow__
    for zz, cs in cases:
        got = polystab._sparse_horner(zz, cs, np.array(exps))
        cache = {}
        powers = {k: polystab._ipow(zz, k, cache) for k in range(1, max(exps) + 1)}

        class P(np.ndarray):  # z ** k -> the kernel's own power of z
            def __pow__(self, k):
                return powers[k] if k in powers else orig_pow(np.asarray(self), k)

        ref = _former_sparse_horner(zz.view(P), cs, exps)
        for a, b in zip(got, ref):
            assert a.dtype == np.asarray(b).dtype
            assert np.array_equal(np.asarray(a), np.asarray(b).view(np.ndarray), equal_nan=True)
            assert a.tobytes() == np.asarray(b).view(np.ndarray).tobytes()


def test_circle_count_counts_the_decided_rows_as_before():
    # the winding numbers are now formed for the decided rows only (-1 on
    # the others); on the decided rows they equal the former expression,
    # written out here, for both orientations; undecided rows occur too
    from analysis import polystab
    rng = np.random.default_rng(11)
    nd, K = 12, 64
    a = rng.standard_normal((60, nd + 1))
    a[:20, -1] = 40.0  # top-heavy: the reversed orientation decides
    a[20:40, 0] = 40.0  # bottom-heavy: the forward one decides
    dev = np.abs(a) * rng.choice([0.0, 1e-3, 0.3], (60, 1))
    count, ok = polystab._circle_count(a, dev, K)
    v = np.fft.fft(a, n=K, axis=1)
    fwd = -np.rint(np.angle(np.roll(v, -1, axis=1) / v).sum(axis=1) / (2.0 * np.pi))
    ph = np.exp(2j * np.pi * ((nd * np.arange(K)) % K) / K)
    vr = np.conj(v * ph)
    rev = nd + np.rint(np.angle(np.roll(vr, -1, axis=1) / vr).sum(axis=1) / (2.0 * np.pi))
    roots_in = np.array([np.sum(np.abs(np.roots(r[::-1])) < 1.0) for r in a])
    assert ok.sum() >= 20 and (~ok).sum() >= 5  # both kinds of rows occur
    for i in np.flatnonzero(ok):
        assert count[i] in (fwd[i], rev[i]) and count[i] == roots_in[i]
    assert ok[:20].sum() >= 5 and ok[20:40].sum() >= 5  # both orientations decide
    assert np.all(count[~ok] == -1)


def test_lifted_bound_exact_zeros_and_values():
    # the in-place rounding bound of the lifted closed form: no NaN, finite
    # where a coefficient has a term, equal
    # between the dense and narrow forms, and its largest value the one the
    # dense form gives (what analysis.spectral reads)
    p = dict(paper_design("path", "human"))
    p["force"] = np.array([1e-9, 0.5, 2.0, 40.0])
    p["k_d"] = np.array([0.0, 0.3, 0.6, 0.9])
    co, rel = _structure_coefficients("path", "human", bound=True, **p)
    (cols, vals, width), rv = _structure_coefficients("path", "human", bound=True,
                                                      narrow=True, **p)
    assert not np.any(np.isnan(rel)) and np.all(np.isfinite(rel[..., cols]))
    assert vals.tobytes() == np.ascontiguousarray(co[..., cols]).tobytes()
    assert np.ascontiguousarray(rv).tobytes() == np.ascontiguousarray(rel[..., cols]).tobytes()
    assert float(rv.max(initial=0.0)) == float(rel.max(initial=0.0))
    zero = co[..., cols] == 0  # where a coefficient is an exact 0 its bound is 0
    assert np.all(rv[zero] == 0.0)


def test_times_one_is_the_product_bitwise():
    # symbolic.plants._times: a * k without the copy where k is the scalar 1;
    # against numpy's product (IEEE: x * 1 = x, signed zeros, inf and nan kept)
    from symbolic.plants import _times

    a = np.array([[-0.0, 0.0, 1e-310, -3.5], [np.inf, -np.inf, np.nan, 7.0]])
    for k in (1.0, np.float64(1.0), np.array(1.0), np.ones(4).sum() / 4.0):
        got = _times(a, k)
        assert got is a
        want = a * k
        assert np.array_equal(got, want, equal_nan=True)
        assert np.array_equal(np.signbit(got), np.signbit(want))
    for k in (9.0, np.float64(-1.0), np.array([1.0, 2.0, 1.0, 1.0])):
        np.testing.assert_array_equal(_times(a, k), a * k)
