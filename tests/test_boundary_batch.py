"""The gain map's batched k_d boundary (analysis.gainmap._boundary_batch)
against the one-by-one route (analysis.stability.stable_kd_intervals per
column, an independent code path: per-point D-decomposition, brentq
confirmation, seven-point spot check): identical pieces to 1e-9 and
identical closed ends, on the cone's paper maps at a coarse size and on
seeded random designs."""

import numpy as np
import pytest

from analysis import gainmap, stability
from analysis.gainmap import gain_map


def _per_column(m, task, user, fixed):
    out = []
    for xv in m.x:
        kw = dict(fixed)
        kw[m.x_name] = float(xv)
        res = stability.stable_kd_intervals(task, user, **kw)
        out.append((tuple(res.intervals), tuple(tuple(c) for c in res.to_dict()["closed"]),
                    res.certified))
    return out


def _assert_same(m, ref):
    assert len(m.boundary) == len(ref)
    for (xv, pieces), closed, (rp, rc, rcert) in zip(m.boundary, m.boundary_closed, ref):
        assert rcert
        assert len(pieces) == len(rp), (xv, pieces, rp)
        np.testing.assert_allclose(np.asarray(pieces, float).reshape(-1),
                                   np.asarray(rp, float).reshape(-1), rtol=0, atol=1e-9)
        assert tuple(tuple(c) for c in closed) == rc


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_cone_paper_map_boundary_equals_per_column(user):
    from models.params import paper_design

    p = paper_design("rcm", user)
    F0 = p["force"]
    m = gain_map("rcm", user, x=("force", 0.25 * F0, 3 * F0, 9),
                 y=("k_d", 0.01, 0.9999, 12), y_spacing="logit")
    assert "batched over the 9 columns" in m.boundary_method
    assert "NOT certified" not in m.boundary_method
    fixed = {k: v for k, v in p.items() if k not in ("force", "k_d")}
    _assert_same(m, _per_column(m, "rcm", user, fixed))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_designs_boundary_equals_per_column(seed):
    rng = np.random.default_rng(seed)
    task = ["rcm", "path", "path"][seed]
    user = ["human", "human", "perfect"][seed]
    x_name = ["force", "human_gain", "c"][seed]
    from models.params import paper_design

    p = dict(paper_design(task, user))
    p["c"] = p["c"] * rng.uniform(0.5, 1.5)
    p["force"] = p["force"] * rng.uniform(0.5, 1.5)
    v0 = p[x_name] if p.get(x_name) else 1.0
    lo, hi = v0 * rng.uniform(0.3, 0.8), v0 * rng.uniform(1.2, 2.5)
    fixed = {k: v for k, v in p.items() if k not in (x_name, "k_d")}
    m = gain_map(task, user, x=(x_name, lo, hi, 5), y=("k_d", 0.0, 0.95, 15),
                 **fixed)
    assert "batched over the 5 columns" in m.boundary_method
    _assert_same(m, _per_column(m, task, user, fixed))


def test_a_disagreeing_cell_redoes_its_column():
    # a map cell that contradicts the batched pieces sends its column to the
    # one-by-one route (the result is then that route's, and the method says so)
    from models.params import paper_design

    p = paper_design("rcm", "perfect")
    fixed = {k: v for k, v in p.items() if k not in ("force", "k_d")}
    m = gain_map("rcm", "perfect", x=("force", 3.0, 8.0, 3), y=("k_d", 0.01, 0.99, 11),
                 method="eigvals", boundary=False)
    xs, ys = np.asarray(m.x), np.asarray(m.y)
    rho = np.array(m.spectral_radius)            # eigenvalues of every cell
    assert rho[3, 1] < 1.0
    params = dict(p)
    bnd, method, closed = gainmap._boundary("rcm", "perfect", "force", "k_d", xs, ys,
                                            params, rho)
    assert "0 because a cell disagreed" in method
    rho[3, 1] = 1.5                              # unstable inside the piece (0, 0.99..)
    bnd2, method2, closed2 = gainmap._boundary("rcm", "perfect", "force", "k_d", xs, ys,
                                               params, rho)
    assert "1 because a cell disagreed" in method2
    ref = stability.stable_kd_intervals("rcm", "perfect", force=float(xs[1]), **fixed)
    assert bnd2[1][1] == tuple(ref.intervals)
    # the other columns are the batched ones, the redone one the one-by-one
    # route's: the two routes agree to the module's 1e-9 (bitwise on the Intel
    # machines of earlier sessions; one ulp apart at force 5.5 under OpenBLAS's
    # AMD EPYC kernels, 0.9167838029176436 against ...435)
    assert [x for x, _ in bnd2] == [x for x, _ in bnd]
    assert bnd2[0] == bnd[0] and bnd2[2] == bnd[2]
    assert closed2 == closed
    for (_, p2), (_, p1) in zip(bnd2, bnd):
        assert len(p2) == len(p1)
        np.testing.assert_allclose(np.asarray(p2, float).reshape(-1),
                                   np.asarray(p1, float).reshape(-1), rtol=0, atol=1e-9)


def test_batch_reports_certified_and_fallback_per_point():
    b = stability.stable_kd_intervals_batch("rcm", "perfect", force=np.array([3.0, 5.0]))
    assert b.certified.shape == (2,) and b.certified.all()
    assert b.fallback.shape == (2,) and not b.fallback.any() and b.n_fallback == 0
