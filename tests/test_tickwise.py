"""Tests of analysis.tickwise: certificates for parameters that change at
every servo tick (and, on the cone, for every force history).

References: dense grids for the exact ranges of the rotation terms; the
lifted plant of symbolic.plant_arrays for the tick model at constant
parameters; linear recursions written out here from the update equations
(``e[k+1] = e[k] + T v[k - d]``, ``v[k] = beta_m(F_k) kappa_k s e_held``,
the cone's ``kappa_k`` from the turn accumulated by the force history), which
give the two counter-examples of issue 10 and the trajectories along which
the certified Lyapunov functions must decrease.
"""

import math

import numpy as np
import pytest
from _once import once

import symbolic
from analysis import certified_kd_max, certify_box
from analysis._common import _spectral_radius
from analysis.tickwise import (
    check_periodic,
    mean_cos_range,
    periodic_lyapunov,
    sin_difference_range,
    tick_family,
)
from models.params import paper_design

pytest.importorskip("cvxpy")

T = 1.0 / 300.0


# --------------------------------------------------------------------------
# exact ranges of the rotation terms
# --------------------------------------------------------------------------
@pytest.mark.parametrize("rect", [
    (0.0, 0.3, 0.01, 0.03),        # the cone's d = 10 range, F in [0.5, 2]
    (1.2, 2.0, 0.3, 0.8),          # crosses cos(Delta + alpha) = 0 inside
    (-1.0, 4.0, 0.2, 3.5),         # several stationary points, alpha > pi
])
def test_rotation_ranges_against_dense_grid(rect):
    dlo, dhi, alo, ahi = rect
    D, A = np.meshgrid(np.linspace(dlo, dhi, 801), np.linspace(alo, ahi, 801))
    q = np.sin(D + A) - np.sin(D)
    lo, hi = sin_difference_range(*rect)
    # exact: the grid cannot leave the range, and comes within its spacing
    assert q.min() >= lo - 1e-12 and q.max() <= hi + 1e-12
    step = 2 * max((dhi - dlo), (ahi - alo)) / 800
    assert q.min() - lo < step and hi - q.max() < step
    kap = q / A
    klo, khi = mean_cos_range(*rect)
    assert kap.min() >= klo - 1e-12 and kap.max() <= khi + 1e-12
    if dlo >= 0 and dhi + ahi <= math.pi:  # the exact (monotone) case
        assert kap.min() == pytest.approx(klo, abs=1e-12)
        assert kap.max() == pytest.approx(khi, abs=1e-12)


# --------------------------------------------------------------------------
# the periodic tick model at constant parameters is the lifted plant
# --------------------------------------------------------------------------
@pytest.mark.parametrize("task, user, kw", [
    ("path", "perfect", {}),
    ("path", "human", dict(human_delay=0.05)),           # merged (L N <= d_h)
    ("path", "human", dict(human_delay=0.0)),            # frame register
    ("path", "perfect", dict(sensor_latency=2 / 30)),    # two frames of latency
    ("rcm", "perfect", dict(servo_delay=10 * T)),        # rotation factor, N = 1
    ("rcm", "human", {}),
    ("rcm", "perfect", dict(sensor_period=10 * T, sensor_latency=10 * T)),
])
def test_constant_parameters_reproduce_the_lifted_plant(task, user, kw):
    design = paper_design(task, user, k_d=0.05)
    design.update(kw)
    fam = tick_family(task, user, k_d=0.05, box={}, **kw)
    A = symbolic.plant_arrays(task, user, **design).A
    assert fam.n_phases == symbolic.structure_of(
        servo_period=T, sensor_period=design["sensor_period"]).sensor_ticks
    assert np.max(np.abs(fam.monodromy(0) - A)) <= 1e-13 * np.max(np.abs(A))


# --------------------------------------------------------------------------
# the path: force changing inside a camera frame (issue 10)
# --------------------------------------------------------------------------
def _path_frame(kd, forces, c=0.004, c_tau=0.3, s=22360.679774997898):
    """Frame map of the path/perfect loop (d = 1 tick, N = 10, L = 1 frame)
    for the per-tick forces, by running the recursion on unit states.

    State at a frame start: (e, v[k-1], held) with held = e at the start of
    the previous frame (m).  Per tick the fixture's normal velocity is
    v = beta_m e_m with beta_m = -c (1 - c_tau) F_k g (the derivation's
    coefficient, symbolic.loop_gains: a = -s beta_m) and the measured
    error e_m = s held (pixels); e advances by T v[k - 1].
    """
    g = kd / (1 - kd)
    out = np.zeros((3, 3))
    for j in range(3):
        e, vp, held = np.eye(3)[j]
        start = e
        for F in forces:
            v = -c * (1 - c_tau) * F * g * s * held
            e, vp = e + T * vp, v
        out[:, j] = (e, vp, start)
    return out


#: Frames of the worst switching found (issue 10): 1 N on ticks 0-8 and 4 N
#: on tick 9 ("low"), or 4 N throughout ("high"), in the order high, low,
#: high, high, low, high, high (the joint spectral radius lower bound of
#: the four extreme frames over products of length <= 9).
_LOW = [1.0] * 9 + [4.0]
_HIGH = [4.0] * 10
_SEQUENCE = [_HIGH, _LOW, _HIGH, _HIGH, _LOW, _HIGH, _HIGH]


def _sequence_growth(kd):
    M = np.eye(3)
    for frame in _SEQUENCE:
        M = _path_frame(kd, frame) @ M
    return _spectral_radius(M) ** (1 / len(_SEQUENCE))


def test_path_switching_inside_frames_destabilises_from_0_1030():
    # the recursion reproduces the lifted plant at constant force
    design = paper_design("path", "perfect", k_d=0.1031)
    for F in (1.0, 4.0):
        A = symbolic.plant_arrays("path", "perfect", **dict(design, force=F)).A
        assert np.allclose(_path_frame(0.1031, [F] * 10), A, rtol=1e-12, atol=1e-15)
    # every constant force of the box is stable at 0.1031 (frozen bound
    # 0.10604 at 4 N) and frame-wise switching stays below 1 there ...
    frozen = [_spectral_radius(_path_frame(0.1031, [F] * 10))
              for F in np.linspace(1.0, 4.0, 7)]
    assert max(frozen) < 0.99
    # ... but this tick-wise switching grows: unstable from k_d ~ 0.1030
    assert _sequence_growth(0.1029) < 1.0 < _sequence_growth(0.1031)


# two tick-wise SDP certificates: ~4.4 s CPU; test_lmi's frozen-bound test
# computes the same four (tests/_once.py), on the same worker
@pytest.mark.slow
@pytest.mark.xdist_group("path-perfect-certified-kd-max")
@pytest.mark.parametrize("formulation", ["common", "poly"])
def test_path_tickwise_certificate_stays_below_the_counterexample(formulation):
    box = {"force": (1.0, 4.0)}
    r = once(certified_kd_max, "path", "perfect", box=box, formulation=formulation,
             k_d_tol=1e-3)
    assert r.time_variation == "tick-wise" and r.variation_assumption == "none"
    assert r.k_d_max is not None and r.k_d_max < 0.1030 < r.k_d_max + 0.02
    assert _sequence_growth(r.k_d_max) < 1.0
    # the lifted model's claim names its assumption
    f = once(certified_kd_max, "path", "perfect", box=box, formulation=formulation,
             k_d_tol=1e-3, time_variation="frame")
    assert "constant within each sensor frame" in f.variation_assumption
    assert "ASSUMES" in f.certificate.claim


def test_path_tickwise_lyapunov_decreases_along_random_tick_forces():
    # the periodic certificate (plant coordinates) along a trajectory of the
    # recursion with an independent random force at every tick; the state
    # at tick i of a frame is (e, v[k-1], held, s held, e at frame start)
    # (phase 0: the first three), the layout of analysis.tickwise
    kd = 0.09
    r = certify_box("path", "perfect", k_d=kd, box={"force": (1.0, 4.0)})
    assert r.certified
    P = r.P
    s = 22360.679774997898
    g = kd / (1 - kd)
    rng = np.random.default_rng(3)
    e, vp, held = 1e-4, 0.0, -2e-4
    start = e
    values = []
    for k in range(600):
        i = k % 10
        if i == 0:
            x = np.array([e, vp, held])
            start = e
        else:
            x = np.array([e, vp, held, s * held, start])
        values.append(x @ P[i] @ x)
        F = rng.uniform(1.0, 4.0) if rng.random() < 0.5 else rng.choice([1.0, 4.0])
        v = -0.004 * 0.7 * F * g * s * held
        e, vp = e + T * vp, v
        if i == 9:
            held = start
    values = np.array(values)
    assert np.all(np.diff(values) < 0)


# --------------------------------------------------------------------------
# the cone: the rotation factor depends on the force history (issue 10)
# --------------------------------------------------------------------------
D_CONE, C_CONE = 10, 5.0


def _cone_ticks(kd, forces):
    """Tick matrices of the cone (perfect user, c_tau = 0, d = 10, N = 1)
    under a force sequence: v[k] = -c F_k g kappa_k e[k] with
    kappa_k = (sin(Delta_k + alpha_k) - sin(Delta_k)) / alpha_k,
    alpha_j = c F_j T, Delta_k = sum of alpha_j over the d previous ticks
    (the commands applied while this one waits), periodic in the sequence."""
    g = kd / (1 - kd)
    P = len(forces)
    alpha = [C_CONE * F * T for F in forces]
    n = 1 + D_CONE
    mats, qs = [], []
    for k in range(P):
        delta = sum(alpha[j % P] for j in range(k - D_CONE, k))
        q = math.sin(delta + alpha[k]) - math.sin(delta)
        A = np.zeros((n, n))
        A[0, 0], A[0, D_CONE] = 1.0, T
        A[1, 0] = -C_CONE * forces[k] * g * q / alpha[k]
        for i in range(2, D_CONE + 1):
            A[i, i - 1] = 1.0
        mats.append(A)
        qs.append(q)
    return mats, qs


def _cone_growth(kd, forces):
    M = np.eye(1 + D_CONE)
    for A in _cone_ticks(kd, forces)[0]:
        M = A @ M
    return _spectral_radius(M) ** (1 / len(forces))


KD_CONE_CASE = 0.7973518152084056  # the worst frozen vertex grows 0.98703 here


def test_cone_force_history_counterexample():
    # constant force: the recursion is the lifted plant (rotation factor
    # kappa(d) at that force)
    design = paper_design("rcm", "perfect", k_d=KD_CONE_CASE)
    design.update(servo_delay=D_CONE * T)
    vert = []
    for F in (0.5, 2.0):
        A = symbolic.plant_arrays("rcm", "perfect", **dict(design, force=F)).A
        assert np.allclose(_cone_ticks(KD_CONE_CASE, [F])[0][0], A, rtol=1e-12)
        vert.append(_spectral_radius(A))
    assert max(vert) == pytest.approx(0.98703, abs=5e-6)
    pattern = [0.5] * 8 + [2.0] * 17
    assert _cone_growth(KD_CONE_CASE, pattern) == pytest.approx(0.99042, abs=5e-6)
    # the lifted model certifies this k_d with a per-tick contraction below
    # the pattern's growth: its claim is about another family (it says so)
    old = certify_box("rcm", "perfect", k_d=KD_CONE_CASE, box={"force": (0.5, 2.0)},
                      servo_delay=D_CONE * T, time_variation="frame", formulation="poly")
    assert "force constant from each sample" in old.assumption
    # the tick-wise certificate covers the pattern: if it certifies, its
    # contraction bounds the pattern's growth
    new = certify_box("rcm", "perfect", k_d=KD_CONE_CASE, box={"force": (0.5, 2.0)},
                      servo_delay=D_CONE * T, formulation="poly")
    assert new.assumption == "none" and "every force history" in new.claim
    if new.certified:
        assert new.certificate.contraction >= 0.99042


def test_cone_certified_bound_below_the_pattern_boundary():
    box = {"force": (0.5, 2.0)}
    r = certified_kd_max("rcm", "perfect", box=box, servo_delay=D_CONE * T,
                         formulation="poly", k_d_tol=1e-3)
    assert r.k_d_max is not None
    pattern = [0.5] * 8 + [2.0] * 17
    assert _cone_growth(r.k_d_max, pattern) < 1.0
    # the pattern destabilises below the frozen bound: the certificate must
    # stay below where it does
    from scipy.optimize import brentq

    kd_pattern = brentq(lambda k: _cone_growth(k, pattern) - 1.0, 0.80, 0.85)
    assert r.k_d_max < kd_pattern < r.frozen_bound[1]


def test_cone_poly_lyapunov_decreases_along_random_force_histories():
    # V = x' P(xi_k) x with P(xi) = (1 - t) P_lo + t P_hi, t the position of
    # the tick's q_k = sin(Delta_k + alpha_k) - sin(Delta_k) in the
    # certified range: it must decrease at every tick of the true
    # history-dependent recursion
    kd = 0.79
    r = certify_box("rcm", "perfect", k_d=kd, box={"force": (0.5, 2.0)},
                    servo_delay=D_CONE * T, formulation="poly")
    assert r.certified
    (name, qlo, qhi), = r.polytope.tick_parameters[0]
    assert name == "q_m"
    P0, P1 = r.P[(0, 0)], r.P[(0, 1)]
    rng = np.random.default_rng(5)
    forces = list(np.where(rng.random(400) < 0.5, rng.choice([0.5, 2.0], 400),
                           rng.uniform(0.5, 2.0, 400)))
    mats, qs = _cone_ticks(kd, forces)
    x = rng.standard_normal(1 + D_CONE) * 1e-3
    values = []
    for A, q in zip(mats, qs):
        assert qlo - 1e-15 <= q <= qhi + 1e-15
        t = (q - qlo) / (qhi - qlo)
        values.append(x @ ((1 - t) * P0 + t * P1) @ x)
        x = A @ x
    assert np.all(np.diff(values) < 0)


# --------------------------------------------------------------------------
# the periodic SDP on small known cases
# --------------------------------------------------------------------------
def test_periodic_lyapunov_known_answers():
    # scalar phases 0.5 then 1.5: the period contracts (0.75) though one
    # phase expands; 0.9 then 1.2 does not (1.08)
    ok = periodic_lyapunov([np.array([[[0.5]]]), np.array([[[1.5]]])])
    assert ok.certified and ok.check.ok
    p0, p1 = ok.P[0][0, 0], ok.P[1][0, 0]
    assert 1.5 ** 2 * p0 < p1 and 0.5 ** 2 * p1 < p0  # the LMIs, by hand
    bad = periodic_lyapunov([np.array([[[0.9]]]), np.array([[[1.2]]])])
    assert not bad.certified and bad.solver == "none"
    # a point that is no certificate fails the numpy check
    assert not check_periodic([np.array([[[0.5]]]), np.array([[[1.5]]])],
                              {0: np.eye(1), 1: np.eye(1)}).ok
    with pytest.raises(ValueError, match="phase 0 has shape"):
        periodic_lyapunov([np.zeros((1, 2, 2)), np.zeros((1, 3, 3))])


def test_path_human_tickwise_certificate_on_a_short_delay():
    # the operator's corrective gain changing every tick (3-tick delay,
    # N = 10): certified, and its frame-start matrix P_0 satisfies the
    # Lyapunov inequality of the lifted plant at every constant K_h of the
    # box (plant_arrays, independent of the tick model)
    kw = dict(human_delay=3 * T)
    box = {"human_gain": (100.0, 600.0)}
    r = certify_box("path", "human", k_d=0.05, box=box, **kw)
    assert r.certified and r.time_variation == "tick-wise"
    design = paper_design("path", "human", k_d=0.05)
    design.update(kw)
    del design["human_gain"]
    A = symbolic.plant_arrays("path", "human", human_gain=np.linspace(100, 600, 11),
                              **design).A
    P0 = r.P[0]
    assert np.linalg.eigvalsh(P0)[0] > 0
    for M in A:
        L = M.T @ P0 @ M - P0
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0


def test_tickwise_sdp_too_large_is_refused_up_front():
    # the operator's 0.15 s delay line (47 states, N = 10): 11 712 variables
    # (phase 0: 1 128, nine of 1 176), refused before cvxpy is called
    with pytest.raises(ValueError, match=r"needs 11712 SDP variables.*max_variables=6000"):
        certify_box("path", "human", k_d=0.05, box={"human_gain": (100.0, 600.0)})
    with pytest.raises(ValueError, match="time_variation='frame'"):
        certified_kd_max("path", "human", box={"human_gain": (100.0, 600.0)})


def test_cone_camera_rotation_terms_inside_their_certified_ranges():
    # cone with a camera (N = 10 ticks per frame, L = 1 frame, d = 1): the
    # command formed at tick k = j N + i uses the sample of tick (j - L) N
    # and acts in tick k + d; its turn is the sum of c F_t T over the
    # commands applied in between (formed at ticks (j - L) N - d .. k - 1).
    # For random force sequences every true q = sin(Delta + alpha_k) -
    # sin(Delta) must lie in the range the family certifies for phase i.
    N, L, d = 10, 1, 1
    fam = tick_family("rcm", "perfect", k_d=0.5, box={"force": (0.1, 0.4)},
                      sensor_period=N * T, sensor_latency=L * T * N)
    ranges = [dict((n, (lo, hi)) for n, lo, hi in p)["q_m"] for p in fam.tick_parameters]
    rng = np.random.default_rng(11)
    F = np.where(rng.random(3000) < 0.5, rng.choice([0.1, 0.4], 3000),
                 rng.uniform(0.1, 0.4, 3000))
    alpha = 5.0 * F * T
    for k in range(3 * N, 3000):
        j, i = divmod(k, N)
        delta = alpha[(j - L) * N - d:k].sum()
        q = math.sin(delta + alpha[k]) - math.sin(delta)
        lo, hi = ranges[i]
        assert lo - 1e-15 <= q <= hi + 1e-15
    # and at constant force the turn is the lifted model's age d + L N + i
    qs = [math.sin((d + L * N + i + 1) * 5 * 0.4 * T) - math.sin((d + L * N + i) * 5 * 0.4 * T)
          for i in range(N)]
    assert all(lo <= q <= hi for q, (lo, hi) in zip(qs, ranges))
