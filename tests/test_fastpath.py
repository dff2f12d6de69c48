"""The fast path of the gain maps against the eigenvalue route.

* the lifted closed form of the human loop (``N > 1``,
  :func:`symbolic.plants._lifted_coefficients`) against ``det(zI - A)`` of
  :func:`symbolic.plant_arrays` interpolated at the roots of unity (an
  independent route: batched LU and an inverse DFT) and against the
  eigenvalues of ``A``;
* the argument-principle root count (:func:`analysis.polystab._circle_count`)
  against polynomials built from known roots;
* maps by the certified polynomial route (``method="auto"``) against
  batched ``numpy.linalg.eigvals`` of the stacked closed-loop matrices
  (``method="eigvals"``), on seeded random designs of every task and user,
  including cells within 1e-7 of the stability boundary;
* a degree-47 one-parameter family with a double dominant root, whose
  spectral radius is known in closed form.
"""

import zlib

import numpy as np
import pytest

from analysis import polycluster, polyradius, polystab
from analysis.gainmap import gain_map
from analysis.stability import stable_kd_intervals
from models.params import SERVO_PERIOD, paper_design
from symbolic.plants import (
    _poly_by_interpolation,
    _structure_coefficients,
    characteristic_coefficients,
    plant_arrays,
)

T = SERVO_PERIOD


def _random_timing(rng, lifted):
    """Whole-tick timing; ``lifted``: sensor slower than the servo."""
    N = int(rng.integers(2, 11)) if lifted else 1
    return dict(servo_delay=int(rng.integers(0, 4)) * T, sensor_period=N * T,
                sensor_latency=int(rng.integers(0, 3)) * N * T,
                human_delay=int(rng.integers(0, 50)) * T)


def _random_human(rng, task, lifted, arm=False):
    p = paper_design(task, "human")
    p.update(_random_timing(rng, lifted))
    p.update(k_d=float(rng.uniform(0.0, 0.6)),
             human_gain=p["human_gain"] * float(rng.uniform(0.0, 4.0)),
             force=p["force"] * float(rng.uniform(0.25, 3.0)),
             c_tau=float(rng.uniform(0.0, 0.9)))
    if arm:
        p.update(arm_mass=float(rng.uniform(0.5, 3.0)),
                 arm_damping=float(rng.uniform(2.0, 50.0)),
                 arm_stiffness=float(rng.uniform(100.0, 1000.0)))
    return p


@pytest.mark.parametrize("task", ["path", "rcm"])
@pytest.mark.parametrize("arm", [False, True])
def test_lifted_closed_form_equals_det_of_the_lifted_matrix(task, arm):
    rng = np.random.default_rng(12 + arm + 2 * (task == "rcm"))
    for _ in range(6):
        p = _random_human(rng, task, lifted=True, arm=arm)
        cs = characteristic_coefficients(task, "human", method="structure", **p)
        A = plant_arrays(task, "human", **p).A
        assert cs.shape == (A.shape[-1] + 1,)
        lam = np.linalg.eigvals(A)
        rho_eig = np.abs(lam).max()
        # every eigenvalue of A (backward stable) is a root of the closed
        # form to a relative residual of rounding size (the eigenvalues near
        # 0, where the long delay lines put ill-conditioned clusters, aside)
        big = lam[np.abs(lam) > 1e-2]
        res = np.abs(np.polyval(cs, big)) / np.polyval(np.abs(cs), np.abs(big))
        assert res.max() < 1e-10, res.max()
        if rho_eig < 2.0:
            # det interpolation is accurate to ~1e-15 times the size of p
            # on the unit circle, which the absolute coefficient sum bounds
            # (it degrades for roots far outside the circle)
            cd = _poly_by_interpolation(A[None])[0]
            np.testing.assert_allclose(cs, cd, rtol=0, atol=1e-13 * np.abs(cs).sum())
            # the dominant pole: roots of the closed form vs eigenvalues of A
            rho_poly = np.abs(np.roots(cs)).max()
            assert abs(rho_eig - rho_poly) <= 1e-9 * max(1.0, rho_eig)


def test_lifted_closed_form_rounding_bound_is_small_on_the_paper_path():
    p = paper_design("path", "human")
    p.update(k_d=np.linspace(0.0, 0.9, 50), force=np.linspace(0.5, 6.0, 40)[:, None])
    coef, rel = _structure_coefficients("path", "human", **p)
    assert coef.shape == (40, 50, 48)
    assert np.all(coef[..., 0] == 1.0)
    # exact zeros where the structure has them (47 - 15 of 48 columns)
    assert np.count_nonzero(coef[5, 5]) < 30
    assert rel.max() < 64 * np.finfo(float).eps


def test_circle_count_matches_known_roots():
    rng = np.random.default_rng(3)
    decided = 0
    for nd in (2, 5, 16, 47):
        for _ in range(60):
            h = nd // 2
            z = rng.uniform(0.05, 1.6, h) * np.exp(1j * rng.uniform(0, np.pi, h))
            roots = np.concatenate([z, z.conj()] + ([rng.uniform(-1.6, 1.6, 1)] if nd % 2
                                                    else []))
            a = np.real(np.poly(roots))[::-1]  # ascending
            count, ok = polystab._circle_count(a[None], np.zeros((1, nd + 1)), 4096)
            if ok[0]:
                decided += 1
                assert count[0] == np.sum(np.abs(roots) < 1.0)
    assert decided > 100  # of 240: the test is not vacuous


def test_circle_count_refuses_a_root_on_the_circle():
    # z^2 + 1 has its roots on |z| = 1: never decided, whatever the samples
    for K in (16, 256, 4096):
        _, ok = polystab._circle_count(np.array([[1.0, 0.0, 1.0]]), np.zeros((1, 3)), K)
        assert not ok[0]
    # a box that contains a polynomial with a root on the circle: refused
    a = np.array([[1.0, 0.0, 1.02]])  # roots at |z| = 1/sqrt(1.02)
    _, ok = polystab._circle_count(a, np.array([[0.0, 0.0, 0.03]]), 4096)
    assert not ok[0]
    _, ok = polystab._circle_count(a, np.array([[0.0, 0.0, 0.01]]), 4096)
    assert ok[0]


def _compare(task, user, x, y, **fixed):
    fast = gain_map(task, user, x=x, y=y, boundary=False, **fixed)
    ref = gain_map(task, user, x=x, y=y, boundary=False, method="eigvals", **fixed)
    np.testing.assert_array_equal(fast.stable, ref.stable)
    tol = 1e-9 * np.maximum(1.0, ref.spectral_radius)
    assert np.all(np.abs(fast.spectral_radius - ref.spectral_radius) <= tol)
    return fast


@pytest.mark.slow
@pytest.mark.parametrize("task", ["path", "rcm"])
@pytest.mark.parametrize("user", ["perfect", "human"])
def test_fast_map_equals_eigvals_on_random_designs(task, user):
    # a seed of the case's name (zlib.crc32: the same in every process; hash()
    # of strings changes with PYTHONHASHSEED, which made these designs differ
    # from run to run)
    rng = np.random.default_rng(zlib.crc32(f"{task}/{user}".encode()))
    F0 = paper_design(task, user)["force"]
    kd_hi = 0.99 if task == "rcm" else 0.5
    for trial in range(4):
        fixed = dict(c_tau=float(rng.uniform(0.0, 0.8)))
        lifted = trial % 2 == 0
        t = _random_timing(rng, lifted)
        if user == "perfect":
            t["human_delay"] = 0.0
        else:
            fixed["human_gain"] = paper_design(task, user)["human_gain"] * float(
                rng.uniform(0.2, 3.0))
        fixed.update(t)
        m = _compare(task, user, ("force", 0.25 * F0, 3.0 * F0, 9), ("k_d", 0.0, kd_hi, 11),
                     **fixed)
        if not (task == "rcm" and user == "human" and lifted):
            assert "certified" in m.method, m.method


@pytest.mark.parametrize("task,user", [("path", "human"), ("rcm", "human"),
                                       ("path", "perfect")])
def test_fast_map_equals_eigvals_next_to_the_boundary(task, user):
    # k_d values 1e-7 .. 1e-4 (relative) on both sides of the first exact
    # upper boundary at the paper force
    p = paper_design(task, user)
    res = stable_kd_intervals(task, user, **{k: v for k, v in p.items() if k != "k_d"})
    hi = res.intervals[0][1]
    off = np.array([-1e-4, -1e-5, -1e-6, -1e-7, 1e-7, 1e-6, 1e-5, 1e-4]) * hi
    kd = hi + off
    F = p["force"]
    fast = gain_map(task, user, x=("force", 0.999999 * F, F, 2),
                    y=("k_d", float(kd[0]), float(kd[-1]), 2), boundary=False)
    del fast  # only the axes' validation; the cells below are the test
    from analysis.spectral import _spectral_radius

    base = {k: v for k, v in p.items() if k not in ("k_d", "force")}
    r_fast, _, note, _ = _spectral_radius(task, user, method="auto", k_d=kd, force=F, **base)
    r_ref, _, _, _ = _spectral_radius(task, user, method="eigvals", k_d=kd, force=F, **base)
    assert note.startswith("certified")
    np.testing.assert_array_equal(r_fast < 1.0, r_ref < 1.0)
    np.testing.assert_array_equal(r_fast < 1.0, off < 0)
    assert np.all(np.abs(r_fast - r_ref) <= 1e-9)


def test_double_dominant_root_of_a_degree_47_family():
    # p_b(z) = ((z - 0.8)^2 - b) (z^45 - 0.3^45): affine in b, roots
    # 0.8 +- sqrt(b) and 45 roots of modulus 0.3, so rho = 0.8 + sqrt(b) for
    # b >= 0 and sqrt(0.64 - b) for b < 0 (closed form); a double root at b = 0
    S = np.zeros(46)
    S[0], S[-1] = 1.0, -0.3 ** 45
    quad = np.array([1.0, -1.6, 0.64])
    b = np.concatenate([np.linspace(-0.05, 0.05, 101), [1e-12, -1e-12, 1e-8, -1e-8]])
    co = np.array([np.polymul(quad - np.array([0.0, 0.0, bb]), S) for bb in b])
    ref = np.where(b >= 0, 0.8 + np.sqrt(np.abs(b)), np.sqrt(0.64 - b))
    rho, nfb, route = polyradius._radius_of_coefficients(lambda ix: co[ix], (b.size,), 4096)
    assert route == "dominant"
    far = np.abs(b) >= 1e-4
    np.testing.assert_allclose(rho[far], ref[far], rtol=0, atol=1e-9)
    # at and next to the double root the cells cannot be certified to 1e-9:
    # they fall back to eigenvalues (counted), accurate to ~sqrt(eps)
    assert nfb >= 1
    near = ~far
    np.testing.assert_allclose(rho[near], ref[near], rtol=0, atol=2e-6)


@pytest.mark.parametrize("task", ["path", "rcm"])
def test_two_parameter_human_map_equals_eigvals(task):
    # human_gain x k_d moves two coefficient groups independently: the
    # dominant root from coarse nodes with Rouche certificates against them
    K0 = paper_design(task, "human")["human_gain"]
    m = _compare(task, "human", ("human_gain", 0.1 * K0, 3.0 * K0, 17),
                 ("k_d", 0.0, 0.3 if task == "path" else 0.9, 19))
    assert "coarse nodes" in m.method, m.method


def test_undecided_cells_take_the_closed_loop_eigenvalues(monkeypatch):
    # a path/human operator (a Monte Carlo sample) whose companion-matrix
    # eigenvalues are off by 1.2e-6 (coefficients down to 1e-30; reference:
    # mpmath roots at 50 digits, 0.645576292269804): with every certificate
    # refused, the cell falls back to the eigenvalues of plant_arrays' A
    from analysis.spectral import _spectral_radius

    g, d, f = 194.8554276418973, 0.23, 2.6316077403201987
    ref = 0.64557629226980444619
    G, F = np.full((2, 2), g), np.full((2, 2), f)
    r, *_ = _spectral_radius("path", "human", method="auto", human_gain=G, force=F,
                             human_delay=d)
    assert np.all(np.abs(r - ref) < 1e-12)  # certified
    monkeypatch.setattr(polystab, "_circle_count",
                        lambda a, dev, K: (np.zeros(a.shape[0], int),
                                           np.zeros(a.shape[0], bool)))
    monkeypatch.setattr(polyradius, "_circle_count", polystab._circle_count)
    monkeypatch.setattr(polyradius, "_certified_radius",
                        lambda cv, *a, **k: (np.zeros(cv.shape[0]),
                                             np.zeros(cv.shape[0], bool)))
    monkeypatch.setattr(polycluster, "_count_inside",
                        lambda cv, *a, **k: (np.zeros(cv.shape[0], int),
                                             np.zeros(cv.shape[0], bool)))
    r, _, note, nfb = _spectral_radius("path", "human", method="auto", human_gain=G,
                                       force=F, human_delay=d)
    assert nfb == 4 and "fell back to eigenvalues of the closed-loop matrices" in note
    assert np.all(np.abs(r - ref) < 1e-12)


def _refuse_shape(monkeypatch):
    """The ring's shape certificate (analysis.polyshape) refusing every cell,
    so that the stages after it decide them."""
    from analysis import polyshape

    monkeypatch.setattr(polyshape, "shape_radius", lambda cv, *a, **k: (
        np.full(cv.shape[0], np.nan), np.full(cv.shape[0], np.nan + 0j),
        np.zeros(cv.shape[0], dtype=bool)))


def test_cluster_stage_agrees_with_eigenvalues(monkeypatch):
    # the cone's logit k_d axis near 1: cells the coarse nodes leave undecided
    # (far nodes, Newton on a non-dominant root of a near-equal-modulus
    # cluster, unstable cells rho 1.3-4 whose node roots are all in the delay
    # ring) go to the cluster stage (analysis.polycluster: warm starts from
    # the grid neighbours, the node's outer roots and the top part of the
    # polynomial; inclusion discs and one circle count); reference: batched
    # eigenvalues of the closed-loop matrices (method="eigvals")
    from analysis.gainmap import gain_map
    from models.params import paper_design

    calls = []
    real = polycluster._cluster_radius

    def spy(cv, *a, **k):
        out = real(cv, *a, **k)
        calls.append((cv.shape[0], int(out[2].sum())))
        return out

    monkeypatch.setattr(polycluster, "_cluster_radius", spy)
    _refuse_shape(monkeypatch)  # (the ring's shape would decide most cells first)
    F0 = paper_design("rcm", "human")["force"]
    kw = dict(x=("force", 0.25 * F0, 3 * F0, 24), y=("k_d", 0.9, 0.9999, 40),
              y_spacing="logit", boundary=False)
    fast = gain_map("rcm", "human", **kw)
    # the largest batch is the stage's first pass (the others: the nodes,
    # and the later passes from newly decided neighbours): most decided there
    big = max(calls)
    assert big[0] > 100 and big[1] > 0.9 * big[0]
    ref = gain_map("rcm", "human", method="eigvals", **kw)
    np.testing.assert_array_equal(fast.stable, ref.stable)
    r, r0 = np.asarray(fast.spectral_radius), np.asarray(ref.spectral_radius)
    assert np.all(np.abs(r - r0) <= 1e-9 * np.maximum(1.0, r0))
    assert (r0 > 1.2).sum() > 100          # the unstable cells are in the test


def test_near_double_root_cells_take_both_roots(monkeypatch):
    # path/human at the paper force: two real dominant roots collide into a
    # complex pair at k_d ~ 0.0394 (the kink of rho along k_d by the
    # eigenvalue route, 4001 points over [0, 0.4]).  The table's pair
    # intervals take both roots of the pair (analysis.polypair._pair_cells);
    # without them, the cells the table's certificates refuse take both roots
    # from nearby starts and one circle count (analysis.polycluster).
    # Reference: batched eigenvalues of the closed-loop matrices
    import re

    from analysis import polychunk, polypair

    F0 = paper_design("path", "human")["force"]
    kw = dict(x=("force", 0.98 * F0, 1.02 * F0, 3), y=("k_d", 0.0392, 0.0396, 41),
              boundary=False)
    ref = gain_map("path", "human", method="eigvals", **kw)
    r0 = np.asarray(ref.spectral_radius)
    seen = {"pair": 0, "cluster": 0}
    pair_cells, pair_table, pair_starts = (polypair._pair_cells, polypair._pair_table,
                                           polycluster.pair_starts)

    def spy_pair(cs, b, *a, **k):
        out = pair_cells(cs, b, *a, **k)
        seen["pair"] += int(out[1].sum())
        return out

    def spy_starts(z, *a):
        seen["cluster"] += z.size
        return pair_starts(z, *a)

    monkeypatch.setattr(polychunk, "_pair_cells", spy_pair)  # its caller
    monkeypatch.setattr(polycluster, "pair_starts", spy_starts)
    for with_pairs in (True, False):
        if not with_pairs:
            def no_pair(*a):
                out = pair_table(*a)
                out["good"][:] = False
                return out

            monkeypatch.setattr(polypair, "_pair_table", no_pair)  # polytable imports it at call time
        seen.update(pair=0, cluster=0)
        m = gain_map("path", "human", **kw)
        if with_pairs:
            assert seen["pair"] >= 20                    # the pair cells decide
        else:
            assert seen["pair"] == 0 and seen["cluster"] >= 20   # the cluster stage
        np.testing.assert_array_equal(m.stable, ref.stable)
        r = np.asarray(m.spectral_radius)
        assert np.all(np.abs(r - r0) <= 1e-9 * np.maximum(1.0, r0))
        assert int(re.search(r"\((\d+) of 123 cells fell back", m.method).group(1)) <= 4


def test_delay_line_routes_agree_with_eigenvalues(monkeypatch):
    # the cone's human loop z^45 (z^2 - z + T a) + T h kappa over the README
    # map's logit k_d axis (coarse): the first pass (Rouche against each
    # cell's own top part, analysis.polydelay._delay_line_radius), the ring's
    # shape (analysis.polyshape) and, with the shape refused, the crossings
    # count of the cluster stage (analysis.polydelay._ring_count, the delay
    # ring's branches as starts) must each decide cells; reference: batched
    # eigenvalues of the closed-loop matrices (method="eigvals")
    from analysis import polydelay, polyshape

    seen = {"first": 0, "ring": 0, "shape": 0}
    first, ring, shape = polydelay._delay_line_radius, polydelay._ring_count, \
        polyshape.shape_radius

    def spy_shape(*a, **k):
        out = shape(*a, **k)
        seen["shape"] += int(out[2].sum())
        return out

    def spy_first(*a, **k):
        out = first(*a, **k)
        seen["first"] += int(out[2].sum())
        return out

    def spy_ring(*a, **k):
        out = ring(*a, **k)
        seen["ring"] += int(out[1].sum())
        return out

    monkeypatch.setattr(polyradius, "_delay_line_radius", spy_first)
    monkeypatch.setattr(polycluster, "_ring_count", spy_ring)
    monkeypatch.setattr(polyshape, "shape_radius", spy_shape)
    F0 = paper_design("rcm", "human")["force"]
    kw = dict(x=("force", 0.25 * F0, 3 * F0, 20), y=("k_d", 0.01, 0.9999, 40),
              y_spacing="logit", boundary=False)
    fast = gain_map("rcm", "human", **kw)
    assert seen["first"] > 300 and seen["shape"] > 50
    _refuse_shape(monkeypatch)
    fast2 = gain_map("rcm", "human", **kw)
    assert seen["ring"] > 50
    ref = gain_map("rcm", "human", method="eigvals", **kw)
    r0 = np.asarray(ref.spectral_radius)
    for m in (fast, fast2):
        np.testing.assert_array_equal(m.stable, ref.stable)
        r = np.asarray(m.spectral_radius)
        assert np.all(np.abs(r - r0) <= 1e-9 * np.maximum(1.0, r0))
    assert 50 < (r0 > 1).sum() < 750      # both sides of the boundary
