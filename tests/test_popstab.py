"""Certified stability decisions (analysis.popstab) against independent routes.

* the unit-circle root count against polynomials built from known roots
  (simple, double and triple roots, roots within 1e-6 of the circle, zero
  roots), never a wrong count when it claims a proof, and a refusal for
  roots on the circle and for boxes that contain such a polynomial;
* :func:`decide_stability` against the eigenvalues of the closed-loop
  matrices of :func:`symbolic.plant_arrays` (``rho < 1``) on seeded random
  designs of every task and user, on points 1e-7..1e-4 (relative) from the
  exact boundary of :func:`analysis.stable_kd_intervals`, and at the path's
  double root;
* :func:`analysis.sweep.monte_carlo_human` (decision only, and with the
  radius) against the eigenvalues of every sample.
"""

import numpy as np
import pytest

from analysis import popstab
from analysis.popstab import _decide_points, _unit_circle_count, decide_stability
from analysis.stability import stable_kd_intervals
from analysis.sweep import SerialExecutor, monte_carlo_human
from models.params import SERVO_PERIOD, paper_design
from symbolic.plants import _structure_coefficients, plant_arrays

T = SERVO_PERIOD


def _eig_rho(task, user, **p):
    A = np.asarray(plant_arrays(task, user, **p).A)
    A = A.reshape(-1, *A.shape[-2:])
    return np.abs(np.linalg.eigvals(A)).max(axis=-1)


def _poly_asc(roots):
    return np.real(np.poly(roots))[::-1].copy()


def test_count_matches_known_roots():
    rng = np.random.default_rng(5)
    decided = total = 0
    for nd in (1, 2, 7, 16, 33, 60):
        for trial in range(40):
            h = nd // 2
            mod = rng.uniform(0.05, 1.6, h)
            if trial % 4 == 0 and h:  # one pair within 1e-6 .. 1e-3 of the circle
                mod[0] = 1.0 + rng.choice([-1, 1]) * 10 ** rng.uniform(-6, -3)
            z = mod * np.exp(1j * rng.uniform(0.01, np.pi - 0.01, h))
            real = [rng.uniform(-1.6, 1.6, 1)] if nd % 2 else []
            roots = np.concatenate([z, z.conj()] + real)
            a = _poly_asc(roots)
            count, ok = _unit_circle_count(a[None], np.zeros((1, nd + 1)))
            total += 1
            if ok[0]:
                decided += 1
                assert count[0] == np.sum(np.abs(roots) < 1.0), (nd, roots)
    assert decided >= 0.9 * total  # the test is not vacuous


@pytest.mark.parametrize("roots,inside", [
    ([0.9, 0.9], 2),                      # double root inside
    ([1.1, 1.1, 0.5], 1),                 # double root outside
    ([-0.95, -0.95, -0.95, 0.2], 4),      # triple root inside
    ([0.0, 0.0, 0.0, 1.3], 3),            # zero roots (trailing zeros)
    ([0.999999, 0.999999, 0.3], 3),       # double root 1e-6 inside
    ([1.000001, 1.000001], 0),            # double root 1e-6 outside
])
def test_count_multiple_and_zero_roots(roots, inside):
    a = _poly_asc(np.array(roots, dtype=complex))
    count, ok = _unit_circle_count(a[None], np.zeros((1, a.size)))
    assert ok[0] and count[0] == inside


def test_count_refuses_roots_on_the_circle():
    for roots in ([1.0, 0.5], [-1.0, 0.2], [1j, -1j], [1.0, 1.0],
                  [np.exp(0.3j), np.exp(-0.3j), 0.1]):
        a = _poly_asc(np.array(roots, dtype=complex))
        for K in (None, 64, 4096):
            _, ok = _unit_circle_count(a[None], np.zeros((1, a.size)), K)
            assert not ok[0], (roots, K)
    # a box that contains a polynomial with roots on the circle: refused;
    # 1 + 1.02 w^2 (roots at |w| = 1/sqrt(1.02)) with a narrower box: decided
    a = np.array([[1.0, 0.0, 1.02]])
    _, ok = _unit_circle_count(a, np.array([[0.0, 0.0, 0.03]]))
    assert not ok[0]
    count, ok = _unit_circle_count(a, np.array([[0.0, 0.0, 0.01]]))
    assert ok[0] and count[0] == 2


def test_count_of_a_row_does_not_depend_on_the_batch(monkeypatch):
    # the refinement's work budget (popstab._MAX_OPEN points a pass) used to
    # mark rows NOT certified when the whole batch's open arcs exceeded it
    # (keeping the rows with the most open arcs): in a batch of 6000 rows
    # with a pair 3e-7 inside the circle, 132 of 200 rows 1e-3 inside that
    # are certified alone were not.  Refused, never wrong; now a larger set
    # of open arcs is split by rows.  Budget cut to 512 points here (same
    # mechanism, 300 rows).  Reference: the known roots.
    rng = np.random.default_rng(11)

    def rows(n, rad):
        out = []
        for _ in range(n):
            th = rng.uniform(0.1, 3.0)
            z = [rad * np.exp(1j * th), rad * np.exp(-1j * th)]
            out.append(_poly_asc(np.concatenate([z, 0.5 * rng.uniform(-1, 1, 10)])))
        return np.array(out)

    a = np.vstack([rows(250, 1 - 3e-7), rows(50, 1 - 1e-3)])
    dev = np.zeros_like(a)
    monkeypatch.setattr(popstab, "_MAX_OPEN", 512)
    count, ok = _unit_circle_count(a, dev)
    alone = [_unit_circle_count(a[i:i + 1], dev[i:i + 1]) for i in range(a.shape[0])]
    assert np.array_equal(ok, [o[0] for _, o in alone])
    assert np.array_equal(count[ok], [c[0] for (c, o) in alone if o[0]])
    assert ok.all() and (count == 12).all()


def test_degree_47_family_with_a_double_root():
    # ((z - 0.8)^2 - b) (z^45 - 0.3^45): roots 0.8 +- sqrt(b) (modulus
    # sqrt(0.64 - b) for b < 0) and 45 of modulus 0.3 (closed form): stable
    # iff -0.36 < b < 0.04; a double root at b = 0
    S = np.zeros(46)
    S[0], S[-1] = 1.0, -0.3 ** 45
    b = np.array([0.0, 1e-12, -1e-12, 0.04 - 1e-9, 0.04 + 1e-9, 0.03, 0.05, -0.5])
    co = np.array([np.polymul([1.0, -1.6, 0.64 - bb], S) for bb in b])
    a = co[:, ::-1].copy()
    stable, ok = _decide_points(a, np.zeros_like(a), 47)
    assert ok.all()
    np.testing.assert_array_equal(stable, (b < 0.04) & (b > -0.36))
    # b = 0.04 puts a root at 1 up to the rounding of 0.64 - 0.04: whatever
    # is claimed must agree with the roots of the rounded coefficients
    co1 = np.polymul([1.0, -1.6, 0.6], S)
    st1, ok1 = _decide_points(co1[None, ::-1].copy(), np.zeros((1, 48)), 47)
    if ok1[0]:
        assert st1[0] == (np.abs(np.roots(co1)).max() < 1.0)


def _random_design(rng, task, user):
    p = paper_design(task, user)
    N = int(rng.integers(1, 11))
    p.update(servo_delay=int(rng.integers(0, 4)) * T, sensor_period=N * T,
             sensor_latency=int(rng.integers(0, 3)) * N * T,
             c_tau=float(rng.uniform(0.0, 0.9)))
    if user == "human":
        p.update(human_delay=int(rng.integers(0, 50)) * T)
    return p


@pytest.mark.parametrize("task", ["path", "rcm"])
@pytest.mark.parametrize("user", ["perfect", "human"])
def test_decision_equals_eigenvalues_on_random_designs(task, user):
    rng = np.random.default_rng(sum(map(ord, task + user)))
    n_cert = n_all = 0
    for trial in range(5):
        p = _random_design(rng, task, user)
        m = 60
        kd = rng.uniform(0.0, 0.99 if task == "rcm" else 0.6, m)
        F = p["force"] * rng.uniform(0.25, 3.0, m)
        extra = {}
        if user == "human":
            extra["human_gain"] = p["human_gain"] * rng.uniform(0.0, 4.0, m)
        base = {k: v for k, v in p.items() if k not in ("k_d", "force", *extra)}
        dec = decide_stability(task, user, k_d=kd, force=F, **extra, **base)
        ref = _eig_rho(task, user, k_d=kd, force=F, **extra, **base) < 1.0
        np.testing.assert_array_equal(dec.stable, ref)
        n_cert += int(dec.certified.sum())
        n_all += m
        assert dec.n_undecided == m - int(dec.certified.sum())
    if task == "path" or user == "perfect" or True:
        assert n_cert >= 0.95 * n_all, (n_cert, n_all)


@pytest.mark.parametrize("task,user", [("path", "human"), ("rcm", "human"),
                                       ("path", "perfect"), ("rcm", "perfect")])
def test_decision_next_to_the_exact_boundary(task, user):
    p = paper_design(task, user)
    res = stable_kd_intervals(task, user, **{k: v for k, v in p.items() if k != "k_d"})
    hi = res.intervals[0][1]
    off = np.array([-1e-4, -1e-5, -1e-6, -1e-7, 1e-7, 1e-6, 1e-5, 1e-4]) * hi
    base = {k: v for k, v in p.items() if k != "k_d"}
    dec = decide_stability(task, user, k_d=hi + off, **base)
    assert dec.certified.all()
    np.testing.assert_array_equal(dec.stable, off < 0)
    np.testing.assert_array_equal(dec.stable, _eig_rho(task, user, k_d=hi + off, **base) < 1)


def test_decision_at_the_path_double_root():
    # path/human at the paper design: two real roots collide into a complex
    # pair where the map's radius route cannot certify (the k_d where the
    # radius is not smooth); the decision there is certified and is the
    # eigenvalues'
    # (the k_d: points of the 3001-point grid over [0, 0.3], every one within
    # 1e-3 of the collision, between 0.0393 and 0.0394 by the eigenvalues,
    # and of the stable set's end 0.19340, and every tenth elsewhere)
    p = paper_design("path", "human")
    grid = np.linspace(0.0, 0.3, 3001)
    near = (np.abs(grid - 0.03935) <= 1e-3) | (np.abs(grid - 0.19340) <= 1e-3)
    kd = grid[near | (np.arange(grid.size) % 10 == 0)]
    base = {k: v for k, v in p.items() if k != "k_d"}
    dec = decide_stability("path", "human", k_d=kd, **base)
    np.testing.assert_array_equal(dec.stable, _eig_rho("path", "human", k_d=kd, **base) < 1)
    assert dec.n_undecided == 0


def test_undecided_points_take_eigenvalues_and_are_counted(monkeypatch):
    monkeypatch.setattr(popstab, "_unit_circle_count",
                        lambda a, dev, K=None: (np.zeros(a.shape[0], int),
                                                np.zeros(a.shape[0], bool)))
    kd = np.array([0.05, 0.1, 0.3, 0.5])
    dec = decide_stability("path", "human", k_d=kd)
    assert dec.n_undecided == 4 and not dec.certified.any()
    assert "NOT certified" in dec.method
    np.testing.assert_array_equal(dec.stable, _eig_rho("path", "human", k_d=kd,
                                                       **{k: v for k, v in paper_design(
                                                           "path", "human").items()
                                                          if k != "k_d"}) < 1)


def test_rounding_bound_of_every_closed_form():
    # bound=True gives a bound for the closed forms that had none (N = 1,
    # perfect lifted): the coefficients are unchanged
    for task, user, extra in (("rcm", "human", {}), ("rcm", "perfect", {}),
                              ("path", "perfect", dict(sensor_period=10 * T))):
        p = paper_design(task, user)
        p.update(extra, k_d=np.linspace(0, 0.9, 7))
        c0, r0 = _structure_coefficients(task, user, **p)
        c1, r1 = _structure_coefficients(task, user, **p, bound=True)
        np.testing.assert_array_equal(c0, c1)
        assert r1 is not None and np.all(r1[c1 != 0] < 64 * np.finfo(float).eps)


def test_monte_carlo_decision_equals_eigenvalues_of_every_sample():
    # k_d = 0.3 splits the path's population (its stable k_d ends near 0.19
    # at 2 N and falls with force)
    mc = monte_carlo_human("path", 400, seed=4, k_d=0.3, executor=SerialExecutor())
    assert 0 < mc.stable.sum() < mc.n
    assert np.all(np.isnan(mc.spectral_radius)) and "not computed" in mc.method
    p = dict(mc.fixed)
    ref = np.empty(mc.n, dtype=bool)
    for d in np.unique(mc.samples["human_delay"]):
        s = mc.samples["human_delay"] == d
        ref[s] = _eig_rho("path", "human", human_gain=mc.samples["human_gain"][s],
                          force=mc.samples["force"][s], human_delay=float(d), **p) < 1
    np.testing.assert_array_equal(mc.stable, ref)
    assert mc.n_undecided == int((~mc.certified).sum())
    assert mc.n_undecided <= 2
    # with the radius: the same decision, and the radius agrees with it
    mr = monte_carlo_human("path", 400, seed=4, k_d=0.3, executor=SerialExecutor(),
                           radius=True)
    np.testing.assert_array_equal(mr.stable, mc.stable)
    far = np.abs(mr.spectral_radius - 1.0) > 1e-9
    np.testing.assert_array_equal((mr.spectral_radius < 1)[far], mr.stable[far])
    assert np.all(np.isinf(mr.convergence_time_s[~mr.stable]))
