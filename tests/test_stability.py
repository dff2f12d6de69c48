"""Exact stable sets (analysis.stability) against closed forms and
independent methods.

References used below:
* scalar loop ``e[k+1] = e[k] - T a e[k - d]``: characteristic polynomial
  ``z^{d+1} - z^d + T a``, stable iff ``0 < T a < 2 sin(pi / (2 (2 d + 1)))``
  with the crossing at ``w = pi / (2 d + 1)`` (classical; d = 0: ``T a < 2``
  at ``z = -1``; d = 1: ``T a < 1`` at ``z = e^{j pi/3}``);
* perfect user, no delays, ``N = 1``: ``k_d* = G / (1 + G)``,
  ``G = 2 / (T c (1 - c_tau) F s kappa)`` (the brief's canonical model);
* the cone's rotating error frame: its per-tick loop gain is ``T a
  kappa(A)``, ``kappa(A) = (sin((A + 1) alpha) - sin(A alpha)) / alpha``,
  ``alpha = c F T``, ``A = d + L`` ticks from the sample to the application
  (hand derivation in tests/test_symbolic_rotating_frame.py; ``kappa = 1``
  for the straight path), so the cone's limits on ``T a`` are the scalar
  loop's divided by ``kappa``;
* lifted perfect path loop: the frame-rate characteristic polynomial
  ``z^{q+L+1}(z - 1) + T a ((N - rho) z + rho)`` of symbolic's docstring,
  whose stability limit in ``T a`` is found here by bisection on
  ``numpy.roots`` (independent of the plant matrices and of the pencil);
* brute-force eigenvalue scans of the plant on fine grids.
"""

import math
import warnings

import numpy as np
import pytest

import symbolic
from analysis._common import _circle_crossings, _spectral_radius
from analysis.stability import (
    StabilityWarning,
    _kd_bisection_baseline,
    stable_intervals,
    stable_kd_intervals,
    stable_kd_intervals_batch,
)
from models.params import paper_design

T = 1.0 / 300.0


def _limit(d):
    """Closed-form stability limit of T a for the scalar loop with delay d."""
    return 2.0 * math.sin(math.pi / (2.0 * (2 * d + 1)))


def _kd_of_Ta(Ta_limit, *, c, c_tau, F, s, T=T):
    G = Ta_limit / (T * c * (1.0 - c_tau) * F * s)
    return G / (1.0 + G)


def _kappa(task, age, *, c, F, T=T):
    """Rotation factor of the cone's error frame (module docstring)."""
    if task == "path":
        return 1.0
    alpha = c * F * T
    return (math.sin((age + 1) * alpha) - math.sin(age * alpha)) / alpha


def _rho(task, user, k_d, **kw):
    d = paper_design(task, user)
    d.pop("k_d")
    d.update(kw)
    return _spectral_radius(symbolic.plant_arrays(task, user, k_d=np.asarray(k_d), **d).A)


# --------------------------------------------------------------------------
# the generic crossing solver on scalar loops
# --------------------------------------------------------------------------
@pytest.mark.parametrize("d", range(0, 7))
def test_circle_crossings_scalar_delay_loop_closed_form(d):
    # state (e[k], ..., e[k-d]); A(a) = A0 + a u v' with u = -T e_0, v = e_d
    n = d + 1
    A0 = np.eye(n, k=-1)
    A0[0, 0] = 1.0
    u = np.zeros(n)
    u[0] = -0.01
    v = np.zeros(n)
    v[d] = 1.0
    _, w, gam, z = _circle_crossings(A0[None], u[None], v[None])
    pos = gam > 0
    i = np.argmin(np.where(pos, gam, np.inf))
    # closed form: first crossing at T a = 2 sin(pi/(2(2d+1))), w = pi/(2d+1)
    assert gam[i] * 0.01 == pytest.approx(_limit(d), rel=1e-13)
    assert w[i] == pytest.approx(math.pi / (2 * d + 1), rel=1e-12)
    assert abs(z[i]) == pytest.approx(1.0, abs=1e-15)


# --------------------------------------------------------------------------
# closed forms of the task models
# --------------------------------------------------------------------------
@pytest.mark.parametrize("task,c,c_tau,F,s", [
    ("rcm", 5.0, 0.0, 0.2, 1.0),
    ("rcm", 2.0, 0.4, 1.5, 1.0),
    ("path", 0.004, 0.3, 2.0, 22360.68),
    ("path", 0.01, 0.6, 0.5, 1000.0),
])
def test_perfect_user_no_delay_closed_form(task, c, c_tau, F, s):
    # k_d* = G / (1 + G), G = 2 / (T c (1 - c_tau) F s kappa(0)), crossing
    # at z = -1 (kappa(0) = sin(alpha)/alpha on the cone, 1 on the path)
    res = stable_kd_intervals(task, "perfect", c=c, c_tau=c_tau, force=F,
                              error_scale=s, servo_period=T, servo_delay=0.0,
                              sensor_period=T, sensor_latency=0.0)
    ref = _kd_of_Ta(2.0 / _kappa(task, 0, c=c, F=F), c=c, c_tau=c_tau, F=F,
                    s=s)
    assert res.method == "d-decomposition"
    assert res.tolerance == 1e-9
    assert len(res.intervals) == 1
    lo, hi = res.intervals[0]
    assert lo == 0.0
    assert hi == pytest.approx(ref, abs=1e-12)
    (cr,) = [c_ for c_ in res.crossings if c_.boundary]
    assert cr.frequency == pytest.approx(math.pi / T, rel=1e-12)
    assert cr.z == pytest.approx(-1.0, abs=1e-12)
    assert res.confirm_max_diff < 1e-9


@pytest.mark.parametrize("d,L", [(1, 0), (2, 0), (1, 2), (0, 3)])
def test_rcm_delay_closed_form(d, L):
    # N = 1: servo delay d ticks plus latency L ticks is a loop delay d + L:
    # T a kappa(d + L) < 2 sin(pi / (2 (2 (d + L) + 1))); d = 1, L = 0 is the
    # brief's T a < 1 (times 1/kappa(1) = 1 + 1.3e-5 for the rotating frame)
    res = stable_kd_intervals("rcm", "perfect", servo_delay=d * T,
                              sensor_latency=L * T, sensor_period=T)
    ref = _kd_of_Ta(_limit(d + L) / _kappa("rcm", d + L, c=5.0, F=0.2),
                    c=5.0, c_tau=0.0, F=0.2, s=1.0)
    assert [(lo, round(hi, 12)) for lo, hi in res.intervals] == [(0.0, round(ref, 12))]
    (cr,) = [c_ for c_ in res.crossings if c_.boundary]
    assert cr.frequency * T == pytest.approx(math.pi / (2 * (d + L) + 1), rel=1e-10)


def test_lifted_perfect_path_against_frame_polynomial():
    # independent: bisection in T a on numpy.roots of the frame-rate polynomial
    # z^{q+L+1}(z-1) + T a ((N - rho) z + rho), d = q N + rho (symbolic docstring)
    N, Lf, d = 10, 1, 3
    q, rho_ = divmod(d, N)

    def stable(Ta):
        p = np.zeros(q + Lf + 3)
        p[0], p[1] = 1.0, -1.0
        p[-2] += Ta * (N - rho_)
        p[-1] += Ta * rho_
        return np.max(np.abs(np.roots(p))) < 1.0

    lo, hi = 1e-6, 1.0
    while hi - lo > 1e-14:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    c, c_tau, F, s = 0.004, 0.3, 2.0, 22360.68
    ref = _kd_of_Ta(lo, c=c, c_tau=c_tau, F=F, s=s)
    res = stable_kd_intervals("path", "perfect", c=c, c_tau=c_tau, force=F,
                              error_scale=s, servo_delay=d * T)
    assert len(res.intervals) == 1
    assert res.intervals[0][1] == pytest.approx(ref, abs=1e-10)


def test_c_tau_one_removes_the_fixture_loop():
    # c_tau = 1: a = 0, so k_d does not matter.  Perfect user: e[k+1] = e[k]
    # (marginal, nothing asymptotically stable); the human loop alone is stable.
    assert stable_kd_intervals("path", "perfect", c_tau=1.0).intervals == ()
    assert stable_kd_intervals("path", "human", c_tau=1.0).intervals == ((0.0, 1.0),)


def test_empty_set_when_the_human_loop_is_too_strong():
    # brute force: no stable point on a 400-point scan either
    res = stable_kd_intervals("path", "human", human_gain=1e5)
    assert res.intervals == ()
    k = np.linspace(0.0, 0.999, 400)
    assert not np.any(_rho("path", "human", k, human_gain=1e5) < 1.0)


# --------------------------------------------------------------------------
# independent brute-force scans
# --------------------------------------------------------------------------
def _scan_agrees(res, task, user, k, **kw):
    rho = _rho(task, user, k, **kw)
    inside = np.array([res.contains(x) for x in k])
    near = np.zeros(k.size, dtype=bool)
    for lo, hi in res.intervals:
        near |= (np.abs(k - lo) < 1e-9) | (np.abs(k - hi) < 1e-9)
    np.testing.assert_array_equal((rho < 1.0)[~near], inside[~near])


@pytest.mark.parametrize("task,user", [("path", "human"), ("rcm", "human"), ("path", "perfect")])
def test_paper_designs_agree_with_eigenvalue_scan(task, user):
    res = stable_kd_intervals(task, user)
    assert res.confirm_max_diff < 1e-9
    _scan_agrees(res, task, user, np.linspace(0.0, 0.9995, 1500))
    # every finite boundary b: spectral radius < 1 just inside, > 1 just outside
    for lo, hi in res.intervals:
        if hi < 1.0:
            r = _rho(task, user, [hi - 1e-9, hi + 1e-9])
            assert r[0] < 1.0 < r[1]


def test_two_stable_pieces_cone_human():
    # found by a scan of the human model (strong corrective gain, soft
    # fixture): a stable piece that starts above 0 and a narrow second one
    kw = dict(human_gain=3.4, c_tau=0.6)
    res = stable_kd_intervals("rcm", "human", **kw)
    assert len(res.intervals) == 2
    (a, b), (c, d) = res.intervals
    assert 0.2 < a < b < c < d < 1.0 and d - c < 1e-5
    # brute force: coarse scan of [0, 0.9995] plus a dense scan of the top
    _scan_agrees(res, "rcm", "human", np.linspace(0.0, 0.9985, 600), **kw)
    _scan_agrees(res, "rcm", "human", np.linspace(0.99865, 0.99875, 801), **kw)
    for x in (a, b, c, d):
        r = _rho("rcm", "human", [x - 2e-9, x + 2e-9], **kw)
        assert (r[0] - 1.0) * (r[1] - 1.0) < 0
    assert res.confirm_max_diff < 1e-9


# --------------------------------------------------------------------------
# other parameters
# --------------------------------------------------------------------------
def test_force_limit_closed_form():
    # "up to what force is k_d = 0.08 stable?"  No delays, N = 1:
    # T c (1 - c_tau) F s g < 2  ->  F* = 2 / (T c (1 - c_tau) s g)
    k_d, c, c_tau, s = 0.08, 0.004, 0.3, 22360.68
    g = k_d / (1 - k_d)
    res = stable_intervals("force", "path", "perfect", k_d=k_d, c=c, c_tau=c_tau,
                           error_scale=s, servo_delay=0.0, sensor_period=T,
                           sensor_latency=0.0)
    assert res.method == "d-decomposition"
    assert res.intervals == ((0.0, pytest.approx(2 / (T * c * (1 - c_tau) * s * g), rel=1e-12)),)


def test_c_tau_piece_not_starting_at_zero():
    # rcm perfect, no delay: per-tick gain T a kappa(0) = T c (1 - c_tau) F g
    # kappa(0); with T c F g kappa(0) = 3 the loop is stable for
    # (1 - c_tau) 3 < 2, i.e. c_tau in (1/3, 1) (open at 1: a = 0)
    g = 3.0 / (T * 5.0 * 0.2 * _kappa("rcm", 0, c=5.0, F=0.2))
    res = stable_intervals("c_tau", "rcm", "perfect", k_d=g / (1 + g),
                           servo_delay=0.0)
    assert res.method == "d-decomposition"
    assert len(res.intervals) == 1
    lo, hi = res.intervals[0]
    assert lo == pytest.approx(1.0 / 3.0, abs=1e-12) and hi == 1.0


def test_human_gain_cone_against_scan():
    # N = 1: the loop is affine rank one in K_h (the human's force enters the
    # velocity channel), so the D-decomposition runs; compare with a scan
    res = stable_intervals("human_gain", "rcm", "human", bounds=(0.0, 20.0))
    assert res.method == "d-decomposition"
    K = np.linspace(0.01, 20.0, 300)
    d = paper_design("rcm", "human")
    d.pop("human_gain")
    rho = _spectral_radius(symbolic.plant_arrays("rcm", "human", human_gain=K, **d).A)
    inside = np.array([res.contains(x) for x in K])
    np.testing.assert_array_equal(rho < 1.0, inside)


def test_grid_fallback_when_lifted_loop_is_not_rank_one():
    # path human: lifted over a frame, K_h enters the tick map N times
    with pytest.warns(StabilityWarning, match="pieces narrower than the grid") as rec:
        res = stable_intervals("human_gain", "path", "human", bounds=(0.0, 20000.0),
                               grid_size=200)
    assert rec[0].filename == __file__  # stacklevel=2: points at the caller
    assert res.method == "grid+brentq" and res.grid_size == 200
    assert len(res.intervals) == 1
    lo, hi = res.intervals[0]
    assert lo == 0.0
    d = paper_design("path", "human")
    d.pop("human_gain")
    r = _spectral_radius(symbolic.plant_arrays(
        "path", "human", human_gain=np.array([hi * (1 - 1e-9), hi * (1 + 1e-9)]), **d).A)
    assert r[0] < 1.0 < r[1]


def test_servo_delay_enumeration_closed_form():
    # T a = 0.5 on the cone: stable iff 0.5 < 2 sin(pi/(2(2d+1))), i.e. d <= 2
    g = 0.5 / (T * 5.0 * 0.2)
    res = stable_intervals("servo_delay", "rcm", "perfect", k_d=g / (1 + g),
                           bounds=(0.0, 6 * T))
    assert res.method == "enumeration" and res.tolerance == 0.0
    assert len(res.intervals) == 1
    assert res.intervals[0][0] == 0.0
    assert res.intervals[0][1] == pytest.approx(2 * T, rel=1e-12)
    assert res.stable == (True, True, True, False, False, False, False)


def test_sensor_latency_enumeration_against_control_poles():
    # independent: python-control poles of closed_loop at each latency
    res = stable_intervals("sensor_latency", "path", "human", bounds=(0.0, 0.2))
    d = paper_design("path", "human")
    for val, st in zip(res.values, res.stable):
        d["sensor_latency"] = val
        ref = np.max(np.abs(symbolic.closed_loop("path", "human", **d).poles())) < 1.0
        assert st == ref


def test_bad_input():
    with pytest.raises(TypeError, match="k_d"):
        stable_kd_intervals("path", "perfect", k_d=0.1)
    with pytest.raises(TypeError, match="colour"):
        stable_kd_intervals("path", "perfect", colour=1)
    with pytest.raises(ValueError, match="c_tau=1.3"):
        stable_kd_intervals("path", "perfect", c_tau=1.3)
    with pytest.raises(ValueError, match="task='knee'"):
        stable_kd_intervals("knee", "perfect")
    with pytest.raises(ValueError, match="param='mass'"):
        stable_intervals("mass", "path", "perfect")
    with pytest.raises(ValueError, match="bounds"):
        stable_intervals("force", "path", "perfect", bounds=(3.0, 1.0))
    with pytest.raises(ValueError, match="human_gain"):
        stable_intervals("human_gain", "path", "perfect")
    with pytest.raises(TypeError, match="force"):
        stable_intervals("force", "path", "perfect", force=2.0)


# --------------------------------------------------------------------------
# batch
# --------------------------------------------------------------------------
def test_batch_matches_single_point_and_baseline():
    F = np.array([[0.5], [2.0], [6.0]])
    ct = np.array([0.0, 0.6])
    b = stable_kd_intervals_batch("path", "perfect", force=F, c_tau=ct, servo_delay=2 * T)
    assert b.shape == (3, 2) and b.n_fallback == 0
    base = _kd_bisection_baseline("path", "perfect", force=F, c_tau=ct, servo_delay=2 * T)
    for i in range(3):
        for j in range(2):
            single = stable_kd_intervals("path", "perfect", force=float(F[i, 0]),
                                         c_tau=float(ct[j]), servo_delay=2 * T)
            assert len(b.intervals[i, j]) == len(single.intervals)
            for p, q in zip(b.intervals[i, j], single.intervals):
                assert p == pytest.approx(q, abs=1e-12)
            # bisection on python-control poles, to 1e-9
            assert b.intervals[i, j][0][1] == pytest.approx(base[i, j], abs=2e-9)
    np.testing.assert_allclose(b.upper_limit(0.01), base, atol=2e-9)


def test_batch_two_pieces_human():
    K = np.array([3.4, 0.2])
    b = stable_kd_intervals_batch("rcm", "human", human_gain=K, c_tau=0.6)
    for i, k in enumerate(K):
        ref = stable_kd_intervals("rcm", "human", human_gain=float(k), c_tau=0.6).intervals
        assert len(b.intervals[i]) == len(ref)
        for p, q in zip(b.intervals[i], ref):
            assert p == pytest.approx(q, abs=1e-12)
    assert len(b.intervals[0]) == 2


def test_result_to_dict_is_json_ready():
    import json

    res = stable_kd_intervals("rcm", "perfect")
    d = res.to_dict()
    assert d["intervals"] == [[0.0, res.intervals[0][1]]]
    json.dumps(d, allow_nan=False)
    with warnings.catch_warnings():
        # the path: the cone's plant is no longer affine in the force (the
        # rotating error frame's kappa depends on c F T), so its force scan
        # falls back to the grid with a StabilityWarning
        warnings.simplefilter("error")
        stable_intervals("force", "path", "perfect").to_dict()


def test_batch_family_shortcut_equals_per_point_decomposition(monkeypatch):
    # A force sweep on the path scales the fixture loop by F: the batch
    # detects it (A0 shared, u v' = beta u0 v0') and decomposes once.  The
    # result must equal the per-point D-decomposition of every point, and
    # the batch with the shortcut switched off.
    import analysis.stability.batch as st_batch  # where the batch calls it
    from models.params import SERVO_PERIOD

    timing = dict(servo_delay=2 * SERVO_PERIOD, sensor_period=SERVO_PERIOD,
                  sensor_latency=3 * SERVO_PERIOD)
    forces = np.linspace(0.5, 4.0, 37)
    fast = stable_kd_intervals_batch("path", "perfect", force=forces, **timing)
    monkeypatch.setattr(st_batch, "_family_factor", lambda *a, **k: None)
    slow = stable_kd_intervals_batch("path", "perfect", force=forces, **timing)
    for F, a, b in zip(forces, fast.intervals, slow.intervals):
        ref = stable_kd_intervals("path", "perfect", force=float(F), **timing).intervals
        assert len(a) == len(b) == len(ref)
        np.testing.assert_allclose(np.array(a), np.array(ref), atol=1e-12)
        np.testing.assert_allclose(np.array(b), np.array(ref), atol=1e-12)


def test_family_factor_rejects_points_that_are_not_gain_multiples():
    from analysis._common import _affine_rank_one
    from analysis.stability import _family_factor
    import symbolic

    g = np.array([0.0, 1.0, 0.25, 3.0])
    kd = g / (1 + g)
    # the human gain changes A0 (the human loop): not a family
    A = symbolic.plant_arrays("path", "human", k_d=kd, human_gain=np.array(
        [[100.0], [300.0]]), c=0.004, c_tau=0.3, force=2.0,
        servo_period=1 / 300, servo_delay=1 / 300, human_delay=0.05).A
    A0, u, v, _, _ = _affine_rank_one(A, g)
    assert _family_factor(A0, u, v) is None
    # forces on the perfect path: a family with beta = F / F0
    A = symbolic.plant_arrays("path", "perfect", k_d=kd, force=np.array(
        [[1.0], [2.5]]), c=0.004, c_tau=0.3, servo_period=1 / 300,
        servo_delay=1 / 300).A
    A0, u, v, _, _ = _affine_rank_one(A, g)
    np.testing.assert_allclose(_family_factor(A0, u, v), [1.0, 2.5], rtol=1e-10)
