"""Tests of the gain map's certified dominant-root route (analysis.polyradius
on the kernels of analysis.polystab, chosen by analysis.spectral): sparse Horner,
Schur-Cohn counts and box certificates, the dominant root through branch
switches and repeated roots, the fallbacks to eigenvalues and their count.

Moved from tests/test_gainmap.py (its "certified dominant-root route" section).
"""

# References: polynomials built from known roots (closed forms), mpmath
# roots at 40 digits, and batched numpy.linalg.eigvals of companion
# matrices built here (independent of the engine's own fallback).
import numpy as np
import pytest

from analysis import polyradius as _pr
from analysis import polystab as _ps
from analysis import spectral as _sp
from analysis.gainmap import gain_map
from models.params import SERVO_PERIOD as T


def _engine(co, chunk=4096):
    """The engine on a coefficient array (m, n + 1), highest power first."""
    co = np.ascontiguousarray(co, dtype=float)
    return _pr._radius_of_coefficients(lambda ix: co[ix], (co.shape[0],), chunk)


def _eig_radius(co):
    """Independent reference: eigenvalues of companion matrices (built here)."""
    m, n = co.shape[0], co.shape[1] - 1
    C = np.zeros((m, n, n))
    C[:, 0, :] = -co[:, 1:]
    C[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.abs(np.linalg.eigvals(C)).max(axis=1)


def _mp_radius(coefs):
    import mpmath

    with mpmath.workdps(40):
        return float(max(abs(r) for r in mpmath.polyroots(
            [mpmath.mpf(float(c)) for c in coefs], maxsteps=400, extraprec=200)))


def _trinomial(b):
    # p_b(z) = z^6 - z^5 + b: the bench loop (2-tick servo, 3-tick sensor delay)
    co = np.zeros((np.size(b), 7))
    co[:, 0], co[:, 1], co[:, 6] = 1.0, -1.0, b
    return co


def test_sparse_horner_matches_dense_polyval():
    rng = np.random.default_rng(3)
    exps = np.array([9, 7, 4, 1, 0])
    cs = [1.0, -0.7, rng.normal(size=50), 2.5, rng.normal(size=50)]
    z = rng.normal(size=50) + 1j * rng.normal(size=50)
    p, dp = _ps._sparse_horner(z, cs, exps)
    dense = np.zeros((50, 10))
    for c, e in zip(cs, exps):
        dense[:, 9 - e] = c
    ref = np.array([np.polyval(d, w) for d, w in zip(dense, z)])
    dref = np.array([np.polyval(np.polyder(d), w) for d, w in zip(dense, z)])
    np.testing.assert_allclose(p, ref, rtol=1e-12)
    np.testing.assert_allclose(dp, dref, rtol=1e-12)


def _random_real_roots(rng, nd, lo=0.0, hi=1.6, gap=1e-3):
    """nd roots (real and conjugate pairs, some exact zeros), |r| not within
    ``gap`` of 1."""
    r = []
    while len(r) < nd:
        mod = rng.uniform(lo, hi)
        if abs(mod - 1.0) < gap:
            continue
        if len(r) <= nd - 2 and rng.random() < 0.5:
            z = mod * np.exp(1j * rng.uniform(0.05, np.pi - 0.05))
            r += [z, np.conj(z)]
        else:
            r.append(mod * rng.choice([-1.0, 1.0]) if rng.random() > 0.15 else 0.0)
    return np.array(r)


@pytest.mark.parametrize("nd", [1, 2, 3, 5, 6, 8])
def test_schur_cohn_counts_the_roots_inside_the_unit_circle(nd):
    # Marden's count against polynomials built from known roots
    rng = np.random.default_rng(nd)
    roots = [_random_real_roots(rng, nd) for _ in range(400)]
    co = np.array([np.real(np.poly(r)) for r in roots])  # highest power first
    X0 = co[:, ::-1].T.copy()  # ascending, (nd + 1, m)
    R = 8 * np.finfo(float).eps * np.abs(X0)
    inside = np.array([(np.abs(r) < 1).sum() for r in roots])
    for count, ok in (_ps._schur_cohn_point(X0, R, nd),
                      _ps._schur_cohn_count(X0, np.zeros_like(X0), R, nd)):
        assert np.array_equal(count[ok], inside[ok])
        assert ok.mean() > 0.9  # not vacuous: most cases certify


def test_schur_cohn_box_certificate_holds_for_every_member():
    # p_b(R w) for b in [bm - hw, bm + hw] (one shared parameter, affine
    # arithmetic): a certified count must hold at every b of the box.
    rng = np.random.default_rng(7)
    nd = 6
    m = 300
    bm = rng.uniform(0.0, 1.2, m)
    hw = bm * rng.uniform(0.0, 0.05, m)
    R = rng.uniform(0.5, 1.1, m)
    pw = R[None, :] ** np.arange(nd + 1)[:, None]
    X0 = np.zeros((nd + 1, m))
    X1 = np.zeros((nd + 1, m))
    X0[6], X0[5], X0[0] = pw[6], -pw[5], bm  # ascending: b - R^5 w^5 + R^6 w^6
    X1[0] = hw
    Rad = 8 * np.finfo(float).eps * (np.abs(X0) + np.abs(X1))
    count, ok = _ps._schur_cohn_count(X0, X1, Rad, nd)
    assert 0.2 < ok.mean() < 1.0  # some certify, some straddle a crossing
    for i in np.flatnonzero(ok):
        for b in np.linspace(bm[i] - hw[i], bm[i] + hw[i], 9):
            r = np.roots([1.0, -1.0, 0, 0, 0, 0, b])
            assert (np.abs(r) < R[i]).sum() == count[i]
    # a box in which a root crosses |z| = R never certifies: b = R^5 |R - 1|
    # puts the real root near R = 0.9 on the circle (z^5 (z - 1) = -b)
    Rc = 0.9
    bc = Rc ** 5 * (1 - Rc)
    pw = Rc ** np.arange(nd + 1)
    X0 = np.zeros((nd + 1, 1))
    X1 = np.zeros((nd + 1, 1))
    X0[6], X0[5], X0[0] = pw[6], -pw[5], bc
    X1[0] = 1e-6 * bc
    _, ok = _ps._schur_cohn_count(X0, X1, np.zeros_like(X0), nd)
    assert not ok[0]


def _boundary_b():
    """b at which z^6 - z^5 + b has a pair on |z| = 1 (mpmath, 30 digits)."""
    import mpmath

    # z = e^{i t}: z^5 (z - 1) = -b real <=> e^{i 5 t}(e^{i t} - 1) real < 0
    f = lambda t: mpmath.im(mpmath.exp(5j * t) * (mpmath.exp(1j * t) - 1))  # noqa: E731
    with mpmath.workdps(30):
        t = mpmath.findroot(f, 0.3)
        return float(-mpmath.re(mpmath.exp(5j * t) * (mpmath.exp(1j * t) - 1)))


def test_dominant_route_on_the_bench_trinomial():
    bstar = 5.0 ** 5 / 6.0 ** 6  # double root z = 5/6 (p = p' = 0)
    bc = _boundary_b()           # rho = 1: a complex pair on the unit circle
    bulk = np.linspace(0.0, 1.5, 3001)
    special = np.array([0.0, bstar * (1 - 1e-7), bstar * (1 + 1e-7),
                        bc * (1 - 1e-6), bc * (1 + 1e-6), bc * (1 - 1e-8), 1e-12])
    b = np.concatenate([bulk, special])
    co = _trinomial(b)
    rho, nfb, route = _engine(co)
    assert route == "dominant"
    assert nfb <= 0.01 * b.size
    # away from the double root eigenvalues are accurate to ~1e-14
    far = np.abs(b - bstar) > 1e-3
    ref = _eig_radius(co)
    np.testing.assert_allclose(rho[far], ref[far], rtol=0, atol=1e-9)
    # near the double root and at the boundary: 40-digit roots
    n = bulk.size
    for i in range(n, b.size):
        assert abs(rho[i] - _mp_radius(co[i])) <= 1e-9, b[i]
    # b = 0: z^5 (z - 1), rho = 1 exactly (marginal); the boundary cells
    assert rho[n] == 1.0
    assert rho[n + 3] < 1.0 < rho[n + 4]


def test_exact_double_root_falls_back_to_eigenvalues():
    # p = z^5 (z - 1) + b* has the double root 5/6 (dominant): no disc
    # certifies it; the cell falls back to companion eigenvalues.
    bstar = 5.0 ** 5 / 6.0 ** 6
    rho, nfb, route = _engine(_trinomial([bstar, bstar]))
    assert nfb == 2
    # eigenvalues of a double root: error ~ sqrt(eps)
    np.testing.assert_allclose(rho, 5.0 / 6.0, atol=1e-7)


def test_dominant_route_through_a_branch_switch():
    # (z - 0.8)(z - 0.1)(z + 0.5 + b) = q + b r: the dominant root switches
    # from 0.8 to -(0.5 + b) at b = 0.3; rho = max(0.8, 0.5 + b) exactly.
    b = np.concatenate([np.linspace(0.0, 0.6, 1201),
                        0.3 + np.array([0.0, 1e-12, -1e-12, 1e-7, -1e-7])])
    q = np.poly([0.8, 0.1, -0.5])
    r = np.concatenate([[0.0], np.poly([0.8, 0.1])])
    co = q[None, :] + b[:, None] * r[None, :]
    rho, nfb, route = _engine(co)
    assert route == "dominant"
    np.testing.assert_allclose(rho, np.maximum(0.8, 0.5 + b), rtol=0, atol=1e-9)
    # the switch itself (0.8 and -0.8, equal moduli) the dominant-root
    # certificate cannot take; the all-roots discs of the rescue certify it
    # (distinct roots), the rest falls back
    assert nfb <= 0.02 * b.size


def test_rescue_all_roots_decides_a_wandering_newton_iterate(monkeypatch):
    # the path/perfect map's cubic z^3 - z^2 + b (z + 0.1111): its dominant
    # pair turns from complex to two close real roots near b = 0.2; a
    # table start interpolated between a complex and a real node leaves
    # Newton wandering between the real roots, and the rescue's all-roots
    # discs (companion starts, disjoint discs) decide such a cell.  Reference:
    # mpmath roots (40 digits) of every cell the rescue saw
    from analysis import polyprofile

    b = np.linspace(0.0, 1.0, 4001)
    co = np.stack([np.ones_like(b), -np.ones_like(b), b, 0.1111 * b], axis=1)
    seen = []
    real = _pr._certified_radius

    def spy(cv, *a, **k):
        out = real(cv, *a, **k)
        seen.append((cv.copy(), out[0], out[1]))
        return out

    monkeypatch.setattr(_pr, "_certified_radius", spy)
    with polyprofile.profiled() as rec:
        rho, nfb, route = _engine(co)
    assert route == "dominant" and nfb == 0
    assert rec.stages["all roots"]["cells"] >= 1
    assert sum(int(ok.sum()) for _, _, ok in seen) >= 1
    for cv, r, ok in seen:
        for row, ri, oki in zip(cv, r, ok):
            if oki:
                assert abs(ri - _mp_radius(row)) <= 1e-9 * max(1.0, ri)
    near = np.flatnonzero(np.abs(b - 0.2) < 0.01)
    ref = np.array([_mp_radius(c) for c in co[near]])
    np.testing.assert_allclose(rho[near], ref, rtol=0, atol=1e-9)
    # with those discs refused, the pair cluster does not decide them; the
    # cluster certificate from their own roots (analysis.polynodes) does
    monkeypatch.setattr(_pr, "_certified_radius",
                        lambda cv, *a, **k: (np.full(cv.shape[0], np.nan),
                                             np.zeros(cv.shape[0], bool)))
    rho2, nfb2, _ = _engine(co)
    assert nfb2 == 0
    np.testing.assert_allclose(rho2[near], ref, rtol=0, atol=1e-9)
    # with that refused too they fall back to eigenvalues, counted (as they did
    # before the all-roots rescue)
    monkeypatch.setattr(_pr, "_own_roots_cells", lambda cv, *a, **k: (
        np.full(cv.shape[0], np.nan), np.zeros(cv.shape[0], bool)))
    rho3, nfb3, _ = _engine(co)
    assert 1 <= nfb3 <= sum(int(ok.sum()) for _, _, ok in seen)
    np.testing.assert_allclose(rho3, rho, rtol=0, atol=1e-7)  # eigenvalue accuracy


def test_dominant_route_with_a_repeated_inner_root():
    # (z - 0.5)^3 (z - 0.95 - b): simple dominant root 0.95 + b, a triple
    # root inside; rho = 0.95 + b exactly
    b = np.linspace(0.0, 0.5, 800)
    q = np.poly([0.5, 0.5, 0.5, 0.95])
    r = -np.concatenate([[0.0], np.poly([0.5, 0.5, 0.5])])
    co = q[None, :] + b[:, None] * r[None, :]
    rho, nfb, route = _engine(co)
    assert route == "dominant" and nfb <= 8
    np.testing.assert_allclose(rho, 0.95 + b, rtol=0, atol=1e-9)


def test_constant_family_with_a_double_dominant_root_falls_back():
    co = np.tile(np.poly([0.9, 0.9, 0.3, -0.2]), (10, 1))
    rho, nfb, route = _engine(co)
    assert route == "dominant" and nfb == 10
    np.testing.assert_allclose(rho, 0.9, atol=1e-7)  # eigenvalue accuracy
    co = np.tile(np.poly([0.9, -0.5, 0.3, 0.3]), (10, 1))  # simple dominant
    rho, nfb, _ = _engine(co)
    assert nfb == 0
    np.testing.assert_allclose(rho, 0.9, rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_one_parameter_families_agree_with_eigvals(seed):
    rng = np.random.default_rng(seed)
    nd = int(rng.integers(3, 11))
    q = np.real(np.poly(_random_real_roots(rng, nd, hi=1.2)))
    r = np.zeros(nd + 1)
    terms = rng.choice(np.arange(1, nd + 1), size=min(nd, 3), replace=False)
    r[terms] = rng.normal(size=terms.size)
    b = np.linspace(0.0, 1.0, 2500) * rng.uniform(0.2, 2.0)
    co = q[None, :] + b[:, None] * r[None, :]
    rho, nfb, route = _engine(co)
    assert route == "dominant"
    ref = _eig_radius(co)
    # eigenvalues are accurate where the dominant root is well separated
    roots = np.linalg.eigvals(_companion(co))
    srt = np.sort(np.abs(roots[:, :, None] - roots[:, None, :]).reshape(b.size, -1), axis=1)
    sep = srt[:, nd + 1] if nd > 1 else np.ones(b.size)  # smallest nonzero distance
    well = sep > 1e-3
    np.testing.assert_allclose(rho[well], ref[well], rtol=0,
                               atol=1e-9 * max(1.0, ref.max()))
    np.testing.assert_allclose(rho, ref, rtol=0, atol=1e-6 * max(1.0, ref.max()))
    assert nfb <= 0.05 * b.size


def _companion(co):
    m, n = co.shape[0], co.shape[1] - 1
    C = np.zeros((m, n, n))
    C[:, 0, :] = -co[:, 1:]
    C[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return C


def test_failed_certificates_fall_back_and_are_counted(monkeypatch):
    kw = dict(servo_delay=2 * T, sensor_period=T, sensor_latency=3 * T, boundary=False)
    axes = dict(x=("force", 0.5, 4.0, 9), y=("k_d", 0.0, 0.6, 7))
    ref = gain_map("path", "perfect", method="eigvals", **axes, **kw)

    # every Schur-Cohn certificate (interval and per cell) refuses
    for name in ("_schur_cohn_count", "_schur_cohn_point"):
        real = getattr(_pr, name)  # as polyradius calls them
        monkeypatch.setattr(_pr, name, lambda *a, real=real: (real(*a)[0],
                                                             np.zeros(a[0].shape[1], bool)))
    # the cluster stage's one count per cell (analysis.polycluster) decides
    # them instead: every cell within 1e-9 of the eigenvalues
    m = gain_map("path", "perfect", method="polynomial", **axes, **kw)
    assert "0 of 63 cells fell back" in m.method
    np.testing.assert_array_equal(m.stable, ref.stable)
    np.testing.assert_allclose(m.spectral_radius, ref.spectral_radius, rtol=0,
                               atol=1e-9 * max(1.0, ref.spectral_radius.max()))
    # and that count and the rescue's all-roots discs refused too: every cell
    # takes eigenvalues, counted
    from analysis import polycluster

    monkeypatch.setattr(polycluster, "_count_inside",
                        lambda cv, *a, **k: (np.zeros(cv.shape[0], int),
                                             np.zeros(cv.shape[0], bool)))
    monkeypatch.setattr(_pr, "_certified_radius",
                        lambda cv, *a, **k: (np.full(cv.shape[0], np.nan),
                                             np.zeros(cv.shape[0], bool)))
    m = gain_map("path", "perfect", method="polynomial", **axes, **kw)
    assert "63 of 63 cells fell back" in m.method
    np.testing.assert_allclose(m.spectral_radius, ref.spectral_radius, rtol=0, atol=1e-12)


def test_dominant_route_independent_of_chunking_and_cache(monkeypatch):
    # the table depends on the group only, every cell's work is elementwise:
    # chunk sizes and the coefficient cache do not change a bit
    kw = dict(x=("force", 0.5, 4.0, 23), y=("k_d", 0.0, 0.6, 19), method="polynomial",
              boundary=False, servo_delay=2 * T, sensor_period=T, sensor_latency=3 * T)
    a = gain_map("path", "perfect", chunk_cells=10**6, **kw)
    monkeypatch.setattr(_pr, "_CACHE_BYTES", 0)  # recompute coefficients in pass 2
    monkeypatch.setattr(_pr, "_DOM_CHUNK", 16)
    b = gain_map("path", "perfect", chunk_cells=37, **kw)
    assert "certified dominant root" in a.method and "certified dominant root" in b.method
    np.testing.assert_array_equal(a.spectral_radius, b.spectral_radius)


def test_routes_by_family():
    # one parameter (force x k_d enter through b = T a): dominant-root route;
    # human_gain x c_tau move two coefficients independently: all roots
    F = np.linspace(0.5, 4.0, 30)[None, :]
    K = np.linspace(0.0, 0.5, 20)[:, None]
    timing = dict(servo_delay=2 * T, sensor_period=T, sensor_latency=3 * T)
    *_, note, _ = _sp._spectral_radius("path", "perfect", method="auto", force=F, k_d=K,
                                        **timing)
    assert note.startswith("certified dominant root")
    *_, note, _ = _sp._spectral_radius("rcm", "human", method="auto",
                                        c_tau=np.linspace(0.05, 0.95, 9)[None, :],
                                        human_gain=np.linspace(0.0, 2.0, 8)[:, None],
                                        human_delay=0.05)
    # core degree 17 > 16: the dominant root from coarse nodes (Rouche)
    assert note.startswith("certified dominant root (Newton from coarse nodes")
    *_, note, _ = _sp._spectral_radius("rcm", "human", method="auto",
                                        c_tau=np.linspace(0.05, 0.95, 9)[None, :],
                                        human_gain=np.linspace(0.0, 2.0, 8)[:, None],
                                        human_delay=0.01)
    assert note.startswith("certified Newton on all roots")


def test_all_roots_route_certifies_cells_with_a_multiple_inner_root(monkeypatch):
    # the cone with the camera every 3 ticks: the rotation factors make it a
    # two-parameter group (all-roots route); at k_d = 0 the lifted loop has
    # deadbeat roots at 0 (a multiple root: no disjoint discs), and coarse
    # warm starts 8 rows away do not separate others.  Those cells take the
    # cluster certificate (dominant discs, one count); reference: mpmath
    # roots (40 digits) of every cell's closed-form polynomial
    from symbolic.plants import characteristic_coefficients
    from models.params import paper_design

    kw = dict(servo_delay=T, sensor_period=3 * T, sensor_latency=3 * T)
    axes = dict(x=("force", 0.01, 0.6, 7), y=("k_d", 0.0, 0.95, 9))
    m = gain_map("rcm", "perfect", boundary=False, **axes, **kw)
    assert m.method.startswith("spectral radius: certified Newton on all roots")
    assert "(0 of 63 cells fell back" in m.method
    p = {k: v for k, v in paper_design("rcm", "perfect").items() if k not in ("force", "k_d")}
    p.update(kw)
    F, K = np.meshgrid(m.x, m.y)
    co = characteristic_coefficients("rcm", "perfect", force=F, k_d=K, method="structure", **p)
    ref = np.array([[_mp_radius(np.trim_zeros(co[i, j], "b")) for j in range(F.shape[1])]
                    for i in range(F.shape[0])])
    np.testing.assert_allclose(m.spectral_radius, ref, rtol=0,
                               atol=1e-9 * max(1.0, ref.max()))
    np.testing.assert_array_equal(m.stable, ref < 1.0)
    # without that certificate those cells fall back to eigenvalues, counted
    monkeypatch.setattr(_pr, "_allroots_cluster", lambda cvals, exps, nd, crel, croots,
                        bad, r: bad)
    m2 = gain_map("rcm", "perfect", boundary=False, **axes, **kw)
    import re

    nfb = int(re.search(r"\((\d+) of 63 cells fell back", m2.method).group(1))
    assert nfb >= F.shape[1]  # the k_d = 0 row at least
    np.testing.assert_allclose(m2.spectral_radius, ref, rtol=0, atol=1e-7)


@pytest.mark.parametrize("n_refined", [1, 4, 6])
def test_table_start_interval_and_start_by_the_definition(n_refined):
    # _table_start finds a cell's sub-interval by compares (<= 4 refined base
    # intervals) or by gathers (more): both against the definition, cell by
    # cell: t = (asinh(b / b_scale) - u_lo) / h, i0 = clip(floor(t), 0, nb - 1),
    # s = min(floor(max((t - i0) sc, 0)), sc - 1) (sc = 2**level of base
    # interval i0), j = off[i0] + s, start zl[j] + ((t - i0) sc - s) dz[j]
    from analysis.polychunk import _table_start

    rng = np.random.default_rng(7 + n_refined)
    nb = 12
    levels = np.zeros(nb, dtype=np.int64)
    levels[rng.choice(nb, n_refined, replace=False)] = rng.choice([2, 5], n_refined)
    sizes = 2 ** levels
    off = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    total = int(sizes.sum())
    tab = dict(nb=nb, u_lo=0.3, h=0.2, scale=sizes.astype(float),
               refined=np.flatnonzero(levels > 0), off=off,
               zl=rng.standard_normal(total) + 1j * rng.standard_normal(total),
               dz=rng.standard_normal(total) + 1j * rng.standard_normal(total))
    fam = dict(b_scale=0.5, nd=3)
    u = rng.uniform(0.25, 0.3 + nb * 0.2 + 0.05, 3000)  # a few beyond both ends
    b = 0.5 * np.sinh(u)
    z, j = _table_start(b, fam, tab)
    t_all = (np.arcsinh(b * (1.0 / 0.5)) - 0.3) * (1.0 / 0.2)
    for i in range(b.size):
        t = float(t_all[i])
        i0 = min(max(int(t), 0), nb - 1)
        sc = int(sizes[i0])
        tt = (t - i0) * sc
        s = min(int(max(tt, 0.0)), sc - 1)
        assert j[i] == off[i0] + s
        w = tt - s
        ref = tab["zl"][j[i]] + w * tab["dz"][j[i]]
        assert abs(z[i] - ref) <= 1e-15 * (abs(ref) + 1.0)


def test_cell_certificates_against_the_roots():
    # _cell_certificates (both separating radii in one Schur-Cohn call) on
    # cubics of known roots: where it says "k roots outside R" for a cell,
    # one of its two radii (between the next modulus and the disc's inner
    # edge) has exactly nd - k roots inside (numpy.roots of the same floats,
    # the reference); and it decides the cells whose gap is wide
    from analysis.polychunk import _CELL_FRACTIONS, _cell_certificates

    rng = np.random.default_rng(11)
    m = 400
    top = rng.uniform(0.3, 1.5, m)
    real = rng.random(m) < 0.5
    ang = rng.uniform(0.2, 2.5, m)
    z1 = np.where(real, top + 0j, top * np.exp(1j * ang))
    inner = top * rng.uniform(0.05, 0.999, m)
    z3 = np.where(real, -inner * rng.uniform(0.2, 1.0, m), inner)  # a real inner root
    z2 = np.where(real, inner + 0j, np.conj(z1))
    rows = np.array([np.real(np.poly([a, b, c])) for a, b, c in zip(z1, z2, z3)])
    k = np.where(real, 1, 2)
    rho2 = np.where(real, inner, np.abs(z3))
    fam = dict(nd=3, exps=np.array([3, 2, 1, 0]))
    cs = [1.0] + [rows[:, i].copy() for i in (1, 2, 3)]
    e = 1e-13 * top
    ok = _cell_certificates(cs, top, e, k, rho2, fam)
    for i in np.flatnonzero(ok):
        mods = np.abs(np.roots(rows[i]))
        Rs = [rho2[i] + f * (top[i] - e[i] - rho2[i]) for f in _CELL_FRACTIONS]
        assert any(np.count_nonzero(mods < R) == 3 - k[i] and not np.any(
            np.abs(mods - R) < 1e-12) for R in Rs)
    wide = top - rho2 > 0.05 * top
    assert ok[wide].mean() > 0.9
