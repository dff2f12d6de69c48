"""Tests of the simulator, models/simulate/ (with robot, sensors, users).

References:
* the canonical linear model of the brief, implemented here independently as
  a tick recursion (e[k+1] = e[k] + T v_n[k-d], v_n = -a e_m - h e[k-d_h]);
* the closed-form stability boundary of the perfect user without delays,
  k_d < G / (1 + G), G = 2 / (T c (1 - c_tau) F s) (brief);
* exact geometry (a rotation about the cone axis keeps the cone; a constant
  offset from a straight line gives area = offset x length);
* the per-step scalar Python loop of the same model (bitwise equal);
* the einsum formulation of eq. (8) in models/fixture.py before its
  component fast path (copied below), bitwise equal;
* for the performance paths, the code each replaces, bitwise: the generic
  tick loop (models.simulate.run._FAST_PATH = False) for the frame loop, _velocity_single for
  the law block, SinePath._solve / _halley for the closest point, the masked
  metric formulas (written out) for their shortcuts, and the single-process
  batch for the batch split over worker processes.
"""

import math

import numpy as np
import pytest

from models import fixture_velocity
from models.fixture import _frame_terms, _velocity_single
from models.params import PIXEL_AREA, paper_design
from analysis.plotting import plot_path, plot_rcm_views
from bench.simulation import _scalar_path_reference
from models.simulate import SimulationResult, simulate
from models.tasks import LinePath, SinePath
from models.users import HumanModel


def _linear(task, user, p, e0, n):
    """The brief's canonical tick model (independent of the simulator)."""
    T = p["servo_period"]
    d = round(p["servo_delay"] / T)
    N = round(p["sensor_period"] / T)
    L = round(p["sensor_latency"] / p["sensor_period"])
    dh = round(p["human_delay"] / T)
    g = p["k_d"] / (1 - p["k_d"])
    a = p["c"] * (1 - p["c_tau"]) * p["force"] * g
    h = p["c"] * p["c_tau"] * p["human_gain"] if user == "human" else 0.0
    s = p["error_scale"]
    e = np.zeros(n + 1)
    e[0] = e0
    vn = np.zeros(n + 1)
    for k in range(n):
        jm = (k // N - L) * N
        em = s * e[jm] if jm >= 0 else 0.0
        eh = e[k - dh] if k >= dh else 0.0
        vn[k] = -a * em - h * eh  # a here excludes s: e_m is in px
        e[k + 1] = e[k] + T * (vn[k - d] if k >= d else 0.0)
    return e


@pytest.mark.parametrize("task, user, k_d, e0, rtol", [
    ("path", "perfect", 0.1, 1e-8, 1e-6),   # stable
    ("path", "perfect", 0.2, 1e-9, 1e-6),   # linearly unstable: grows
    ("path", "human", 0.08, 1e-8, 1e-6),
    ("rcm", "perfect", 0.5, 1e-6, 1e-4),
    ("rcm", "human", 0.08, 1e-6, 1e-4),
])
def test_canonical_configuration_is_the_linear_model(task, user, k_d, e0, rtol):
    # small error: the law departs from its linearisation by O(e0^2)
    # (measured: relative 5.7e-10 at e0 = 1e-8 m, scaling as e0^2); the RCM's
    # exact rotation adds O((omega T)^2) ~ 1e-5 cross terms (measured 5e-6)
    r = simulate(task, user, k_d=k_d, canonical=True, initial_error=e0,
                 duration=2.0, record_stride=1, progress=False)
    p = paper_design(task, user, k_d=k_d)
    ref = _linear(task, user, p, e0, r.errors.size - 1)
    scale = np.max(np.abs(ref))
    np.testing.assert_allclose(r.errors, ref, atol=rtol * scale)


@pytest.mark.parametrize("factor, grows", [(0.98, False), (1.02, True)])
def test_stability_boundary_closed_form(factor, grows):
    # perfect user, no delays, N = 1: e[k+1] = (1 - T a) e[k], stable iff
    # k_d < G/(1+G) with G = 2 / (T c (1 - c_tau) F s) (brief)
    p = paper_design("path", "perfect")
    T = p["servo_period"]
    G = 2.0 / (T * p["c"] * (1 - p["c_tau"]) * p["force"] * p["error_scale"])
    g = factor * G
    r = simulate("path", "perfect", k_d=g / (1 + g), canonical=True,
                 servo_delay=0.0, sensor_period=T, sensor_latency=0.0,
                 initial_error=1e-9, duration=1.0, progress=False)
    growth = float(r.metrics["growth"])
    assert (growth > 1.0) == grows
    # the per-tick factor |1 - T a| = |1 - 2 factor| predicts it
    n = r.options["n_ticks"]
    expected = abs(1 - 2 * factor) ** n
    if not grows:
        assert growth < 10 * expected ** 0.75 + 1e-12


@pytest.mark.slow
def test_open_loop_rcm_drifts_outwards_and_twist_hold_does_not():
    # joint rates held over a tick (forward Euler in joint space) spiral out
    r = simulate("rcm", "perfect", k_d=0.0, revolutions=2, record_stride=30,
                 progress=False)
    e = r.errors
    assert e[0] == 0.0
    t = r.time
    one = e[np.searchsorted(t, t[-1] / 2)]
    assert 0 < one < e[-1]                      # grows, outwards
    assert np.all(np.diff(e) >= -1e-15)         # monotonic
    # first-order estimate: the cone angle grows by (omega T) / 2 * tan-like
    # factors per tick; at 1 rad/s and T = 1/300 s about 0.3 deg a turn
    assert math.degrees(e[-1]) == pytest.approx(0.62, rel=0.1)
    # the exact rotation about the cone axis keeps the tool on the cone
    r2 = simulate("rcm", "perfect", k_d=0.0, revolutions=1, joint_hold="twist",
                  record_stride=30, progress=False)
    assert np.max(np.abs(r2.errors)) < 1e-12
    assert float(r2.metrics["revolutions"]) == pytest.approx(1.0, abs=2e-3)


def test_closed_loop_converges_at_the_linear_rate():
    # autonomous RCM, k_d = 0.5: a = c (1 - c_tau) F g = 5 * 1 * 0.2 * 1 /s
    r = simulate("rcm", "perfect", k_d=0.5, initial_error=0.05, duration=3.0,
                 joint_hold="twist", record_stride=1, progress=False)
    t, e = r.time, r.errors
    i = np.searchsorted(t, 2.0)
    # continuous-time estimate exp(-a t) (delays of 1 tick shift it by T)
    assert e[i] / e[0] == pytest.approx(math.exp(-1.0 * 2.0), rel=0.02)
    # with the joint-rate hold it converges to the drift's small offset
    r = simulate("rcm", "perfect", k_d=0.5, initial_error=0.05, revolutions=1,
                 progress=False)
    assert float(r.metrics["final_error"]) < 2e-3
    # the cooperative path task closes a 1 mm initial error
    r = simulate("path", "human", initial_error=1e-3, duration=4.0,
                 progress=False)
    assert abs(r.errors[0]) == pytest.approx(1e-3, rel=1e-9)
    assert abs(r.errors[-1]) < 1e-4
    assert not bool(r.diverged)


def test_batch_equals_single_runs_and_determinism():
    kd = np.array([0.0, 0.08])
    seeds = np.array([[1], [2], [3]])
    b = simulate("path", "human", k_d=kd, seed=seeds, duration=1.0,
                 progress=False)
    assert b.batch_shape == (3, 2)
    for i in range(3):
        for j in range(2):
            s = simulate("path", "human", k_d=kd[j], seed=int(seeds[i, 0]),
                         duration=1.0, progress=False)
            np.testing.assert_array_equal(b.states[:, i, j], s.states)
            np.testing.assert_array_equal(b.errors[:, i, j], s.errors)
            for key in s.metrics:
                np.testing.assert_array_equal(b.metrics[key][i, j],
                                              s.metrics[key])
    again = simulate("path", "human", k_d=kd, seed=seeds, duration=1.0,
                     progress=False)
    np.testing.assert_array_equal(again.states, b.states)
    # different seeds give different operators
    assert not np.array_equal(b.states[:, 0, 1], b.states[:, 1, 1])
    rb = simulate("rcm", "human", k_d=[0.0, 0.08], seed=5, duration=0.5,
                  progress=False)
    rs = simulate("rcm", "human", k_d=0.08, seed=5, duration=0.5, progress=False)
    np.testing.assert_allclose(rb.states[:, 1], rs.states, rtol=0, atol=1e-15)


def test_vectorised_loop_equals_scalar_reference_loop():
    # the benchmark's per-step scalar Python loop is the same model
    p = paper_design("path", "human")
    geom = SinePath(end=1.0)
    r = simulate("path", "human", seed=[4, 9], duration=1.5, path=geom,
                 progress=False)
    n = r.options["n_ticks"]
    for i, s in enumerate((4, 9)):
        ref = _scalar_path_reference(p, HumanModel(), n, s, path=geom)
        assert ref["final"] == (r.states[-1, i, 0], r.states[-1, i, 1])
        np.testing.assert_array_equal(ref["errors"], r.errors[:, i])
        np.testing.assert_array_equal(ref["time"], r.time)
        np.testing.assert_array_equal(ref["states"], r.states[:, i])
        np.testing.assert_array_equal(ref["s"], r.along[:, i])
        np.testing.assert_array_equal(ref["forces"], r.forces[:, i])
        # the metrics: the same formulas in Python floats (record-order
        # sums; math.cos and numpy's cos may differ in the last bit)
        assert ref["metrics"].keys() <= r.metrics.keys()
        for key, v in ref["metrics"].items():
            assert v == pytest.approx(float(r.metrics[key][i]), rel=1e-13, abs=0), key
    # a run that ends between frames keeps one record per frame and the last
    n2 = n - 3
    r2 = simulate("path", "human", seed=4, duration=n2 / 300, path=geom,
                  progress=False)
    ref = _scalar_path_reference(p, HumanModel(), n2, 4, path=geom)
    assert len(ref["time"]) == len(ref["forces"]) == r2.time.size
    np.testing.assert_array_equal(ref["states"], r2.states)
    np.testing.assert_array_equal(ref["forces"], r2.forces)


def _einsum_velocity(f, D, u, c, c_tau, k_d):
    """Eq. (8) with eq. (11), single direction: the einsum formulation of
    models/fixture.py at commit 87d71aa (before the component fast path)."""
    def unit(d):
        amax = np.max(np.abs(d), axis=-1, keepdims=True)
        ds = np.divide(d, amax, out=np.zeros_like(d), where=amax > 0)
        nrm = np.linalg.norm(ds, axis=-1, keepdims=True)
        return np.divide(ds, nrm, out=np.zeros_like(ds), where=nrm > 0)

    def proj(d, x):
        d = unit(d)
        return d * np.einsum("...i,...i->...", d, x)[..., None]

    k = np.asarray(k_d, dtype=float)[..., None]
    fD = proj(D, f)
    uK = u - proj(D, u)
    fn = np.linalg.norm(f, axis=-1, keepdims=True)
    g = (1.0 - k) * fD + k * fn * uK
    scale = fn * ((1.0 - k) + k * np.linalg.norm(u, axis=-1, keepdims=True))
    zero = np.linalg.norm(g, axis=-1) <= (f.shape[-1] * np.finfo(float).eps
                                           * scale)[..., 0]
    d = unit(g) * ~zero[..., None]
    fD = d * np.einsum("...i,...i->...", d, f)[..., None]
    ct = np.asarray(c_tau, dtype=float)[..., None]
    return np.asarray(c, dtype=float)[..., None] * (fD + ct * (f - fD))


@pytest.mark.parametrize("m", [2, 3, 6])
def test_fast_path_of_the_law_is_bitwise_the_einsum_formulation(m):
    rng = np.random.default_rng(m)
    B = 64
    f = rng.normal(size=(B, m)) * 10 ** rng.uniform(-3, 3, (B, 1))
    f[:3] = 0.0
    D = rng.normal(size=(B, m))
    D[3] = 0.0
    u = rng.normal(size=(B, m)) * 10 ** rng.uniform(-6, 2, (B, 1))
    c, ct, kd = rng.uniform(0.1, 5, B), rng.uniform(0, 1, B), rng.uniform(0, 0.99, B)
    ref = _einsum_velocity(f, D, u, c, ct, kd)
    v = fixture_velocity(f, D[..., None], u, c=c, c_tau=ct, k_d=kd)
    np.testing.assert_array_equal(v, ref)
    # the simulator's direct call on component-first arrays
    vc = _velocity_single(f.T, D.T, c, ct, kd, _frame_terms(D.T, u.T, kd))
    np.testing.assert_array_equal(vc.T, ref)


def test_divergence_is_flagged_with_finite_metrics():
    # k_d far above the closed-form boundary (0.83 for these defaults): the
    # error grows until the (small) bound is crossed
    kd = np.array([0.05, 0.95])
    r = simulate("path", "perfect", k_d=kd, canonical=True, initial_error=1e-7,
                 divergence_bound=1e-5, duration=2.0, progress=False)
    assert r.diverged.tolist() == [False, True]
    assert math.isinf(r.divergence_time[0])
    assert 0 < r.divergence_time[1] < 2.0
    for key, val in r.metrics.items():
        assert np.all(np.isfinite(val)), key
    assert r.metrics["max_error"][1] >= 1e-5
    assert r.metrics["growth"][1] > 1.0 > r.metrics["growth"][0]
    # the diverged member is frozen after its divergence
    after = r.time > r.divergence_time[1] + 0.1
    assert np.ptp(r.states[after, 1], axis=0).max() == 0.0
    # the stable member is unaffected by its diverging neighbour
    s = simulate("path", "perfect", k_d=0.05, canonical=True, initial_error=1e-7,
                 divergence_bound=1e-5, duration=2.0, progress=False)
    np.testing.assert_array_equal(r.errors[:, 0], s.errors)


def test_path_metrics_on_a_constant_offset():
    # hard open-loop fixture on a straight line: the tool moves parallel to
    # the line at the initial offset, so area = offset x length exactly, and
    # it starts one servo tick late (servo delay)
    p = paper_design("path", "perfect")
    length, off = 0.02, 1e-3
    r = simulate("path", "perfect", k_d=0.0, c_tau=0.0, path=LinePath(length),
                 initial_error=off, progress=False)
    m = r.metrics
    assert bool(m["completed"])
    assert float(m["area"]) == pytest.approx(off * length, rel=1e-12)
    assert float(m["area_px"]) == pytest.approx(off * length / PIXEL_AREA,
                                                rel=1e-12)
    assert float(m["mean_distance"]) == pytest.approx(off, rel=1e-12)
    expected_t = p["servo_period"] + length / (p["c"] * p["force"])
    assert float(m["execution_time"]) == pytest.approx(expected_t, abs=1e-9)
    assert float(m["mean_error"]) == pytest.approx(off, rel=1e-12)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(task="plane"), ValueError, "task"),
    (dict(user="robot"), ValueError, "user"),
    (dict(c_tau=1.3), ValueError, "c_tau=1.3"),
    (dict(k_d=1.0), ValueError, "k_d=1"),
    (dict(c=0.0), ValueError, "c=0"),
    (dict(force=-1.0), ValueError, "force=-1"),
    (dict(human_gain=-2.0), ValueError, "human_gain"),
    (dict(servo_period=0.0), ValueError, "servo_period"),
    (dict(duration=-1.0), ValueError, "duration"),
    (dict(servo_delay=0.005), ValueError, "servo_delay"),
    (dict(sensor_period=1 / 45), ValueError, "sensor_period"),
    (dict(sensor_latency=0.05), ValueError, "sensor_latency"),
    (dict(human_delay=0.151), ValueError, "human_delay"),
    (dict(servo_period=[0.01, 0.02]), ValueError, "servo_period"),
    (dict(revolutions=2), ValueError, "revolutions"),
    (dict(task="rcm", duration=1.0, revolutions=2), ValueError, "not both"),
    (dict(seed=-1), ValueError, "seed"),
    (dict(seed=1.5), ValueError, "seed"),
    (dict(initial_error=0.01), ValueError, "initial_error"),
    (dict(user="perfect", human_gain=10.0), ValueError, "human_gain"),
    (dict(record_stride=0), ValueError, "record_stride"),
    (dict(path="circle"), ValueError, "path"),
    (dict(task="rcm", path="sine"), ValueError, "path"),
    (dict(joint_hold="euler"), ValueError, "joint_hold"),
    (dict(velocity_lag=-0.01), ValueError, "velocity_lag"),
    (dict(sensor_noise=-1.0), ValueError, "sensor_noise"),
    (dict(k_d=[0.1, 0.2], c_tau=[0.1, 0.2, 0.3]), ValueError, "broadcast"),
    (dict(progress="yes"), ValueError, "progress"),
    (dict(kd=0.1), TypeError, "kd"),
])
def test_bad_input(kwargs, exc, match):
    kw = dict(task="path", user="human", duration=0.1, progress=False)
    kw.update(kwargs)
    if "revolutions" in kwargs:
        kw.pop("duration")
        if "duration" in kwargs:
            kw["duration"] = kwargs["duration"]
    task, user = kw.pop("task"), kw.pop("user")
    with pytest.raises(exc, match=match):
        simulate(task, user, **kw)


def test_result_object_and_helpers():
    r = simulate("rcm", "human", k_d=[0.0, 0.08], revolutions=0.2,
                 record_stride=10, progress=False)
    assert isinstance(r, SimulationResult)
    n = r.time.size
    assert r.states.shape == (n, 2, 6) and r.tool.shape == (n, 2, 3)
    assert r.forces.shape == (n, 2, 3) and r.errors.shape == (n, 2)
    np.testing.assert_allclose(np.linalg.norm(r.tool, axis=-1), 1.0, atol=1e-12)
    one = r.member(1)
    assert one.batch_shape == ()
    np.testing.assert_array_equal(one.errors, r.errors[:, 1])
    s = one.summary()
    assert s["error_unit"] == "rad" and s["diverged"] is False
    assert s["divergence_time_s"] is None
    with pytest.raises(ValueError, match="single member"):
        r.summary()
    arts = plot_rcm_views(r, member=0, label="open loop")
    assert len(arts) >= 2
    p = simulate("path", "human", duration=0.5, progress=False)
    assert p.error_unit == "m" and p.tool.shape[-1] == 3
    assert len(plot_path(p)) == 2


def test_human_extras_and_options_run():
    # arm impedance, true-error operator, velocity lag, sensor noise and
    # quantisation: runs stay finite and the canonical human has no noise
    h = HumanModel(sees="true").with_arm()
    r = simulate("path", "human", human=h, velocity_lag=0.01,
                 sensor_noise=1e-5, sensor_resolution=2e-6, duration=1.0,
                 seed=[0, 1], progress=False)
    assert np.all(np.isfinite(r.errors)) and not r.diverged.any()
    assert not np.array_equal(r.errors[:, 0], r.errors[:, 1])
    c = simulate("path", "human", canonical=True, seed=[0, 1], duration=0.5,
                 progress=False)
    np.testing.assert_array_equal(c.errors[:, 0], c.errors[:, 1])
    rr = simulate("rcm", "human", human=HumanModel().with_arm(), duration=0.5,
                  sensor_resolution=1e-4, progress=False)
    assert np.all(np.isfinite(rr.errors))


def test_progress_bar_runs(capsys):
    simulate("path", "perfect", duration=0.1, progress=True)
    assert "simulate" in capsys.readouterr().err


def test_paper_path_trials_table():
    from models.simulate import paper_path_trials

    r, tab = paper_path_trials(0.08, c_taus=(0.0, 0.6), seeds=(0, 1),
                               duration=2.0, progress=False)
    assert r.batch_shape == (2, 2)
    np.testing.assert_array_equal(tab["c_tau"], [0.0, 0.6])
    a = r.metrics["area_px"]
    np.testing.assert_allclose(tab["error_mean_px"], a.mean(axis=1))
    np.testing.assert_allclose(tab["error_std_px"], a.std(axis=1, ddof=1))
    np.testing.assert_allclose(tab["time_mean_s"],
                               r.metrics["execution_time"].mean(axis=1))


# --------------------------------------------------------------------------
# Performance paths of the simulator, each against the generic code it
# replaces, bitwise (reference: the generic tick loop of models/simulate/core.py,
# selected with _FAST_PATH = False; the law's fast block against
# models.fixture._velocity_single).
# --------------------------------------------------------------------------
_T = 1 / 300
_FRAME_LOOP_CASES = {
    "default": dict(user="human", seed=[0, 1, 2], duration=1.5),
    "single": dict(user="human", seed=3, duration=1.0),
    "no delay, no latency": dict(user="human", seed=[1, 2], servo_delay=0.0,
                                 sensor_latency=0.0, human_delay=0.0,
                                 duration=1.0),
    "delay over a frame": dict(user="human", seed=[1, 2], servo_delay=12 * _T,
                               sensor_latency=2 / 30, human_delay=7 * _T,
                               duration=1.0),
    "odd frame, partial last frame": dict(
        user="human", seed=[1, 2], sensor_period=7 * _T,
        sensor_latency=7 * _T, duration=1.01),
    "camera noise, quantisation, force noise, stride 2 frames": dict(
        user="human", seed=[1, 2, 1], sensor_noise=2e-5,
        sensor_resolution=5e-6, human=HumanModel(force_noise=0.05),
        record_stride=20, duration=1.0),
    "no tremor, no push variation, gains": dict(
        user="human", seed=[[0], [1]], c_tau=[0.0, 0.6, 1.0],
        k_d=[0.0, 0.08, 0.2], human=HumanModel(tremor=0.0, push_variation=0.0),
        duration=1.0),
    "perfect user on the line, one diverges": dict(
        user="perfect", canonical=True, k_d=[0.05, 0.95], initial_error=1e-7,
        divergence_bound=1e-5, duration=1.0),
    "all diverge (early stop)": dict(
        user="human", k_d=[0.6, 0.9], seed=[0, 1], divergence_bound=1e-4,
        servo_delay=4 * _T, duration=2.0),
    "all diverge in the second frame of a law block": dict(
        user="human", k_d=[0.5, 0.9], seed=[0, 1], divergence_bound=8e-5,
        servo_delay=4 * _T, duration=1.0),
    "noise chunk boundary inside a two-frame block": dict(
        user="human", seed=[1, 2], sensor_period=9 * _T, sensor_latency=9 * _T,
        human=HumanModel(force_noise=0.05), sensor_noise=1e-5, duration=7.0),
    "end point reached": dict(user="human", seed=[0, 1, 2],
                              c=[0.004, 0.006, 0.008], path=SinePath(end=0.02)),
}


@pytest.mark.parametrize("name", list(_FRAME_LOOP_CASES))
def test_frame_loop_is_bitwise_the_generic_loop(monkeypatch, name, count_calls, assert_same_run):
    import importlib

    sim = importlib.import_module("models.simulate.run")
    kw = dict(_FRAME_LOOP_CASES[name])
    user = kw.pop("user")
    calls = count_calls(sim, "_run_path_frames")
    fast = simulate("path", user, progress=False, **kw)
    assert calls == [1]  # the frame loop ran
    monkeypatch.setattr(sim, "_FAST_PATH", False)
    ref = simulate("path", user, progress=False, **kw)
    assert calls == [1]  # ... and the reference did not use it
    assert_same_run(fast, ref)


def test_law_block_is_bitwise_the_law_including_degenerate_members(count_calls):
    import importlib

    sim = importlib.import_module("models.simulate.fast")
    fallbacks = count_calls(sim, "_velocity_single", _velocity_single)
    rng = np.random.default_rng(7)
    B, n = 48, 10
    c, ct, kd = rng.uniform(0.1, 5, B), rng.uniform(0, 1, B), rng.uniform(0, 0.99, B)
    D = rng.normal(size=(2, B))
    u = rng.normal(size=(2, B)) * 10 ** rng.uniform(-6, 2, B)
    law = sim._LawBlock(n, B, c, ct, kd)
    for case, fallback in (("regular", False), ("zero force", True),
                           ("zero direction", False), ("nan", True),
                           ("inf", True)):
        fallbacks.clear()
        f = rng.normal(size=(2, n, B)) * 10 ** rng.uniform(-3, 3, (1, n, B))
        Dc = D.copy()
        if case == "zero force":
            f[:, 3, 5] = 0.0          # ||f|| = 0: D_g = 0 by eq. (11)'s guard
        elif case == "zero direction":
            Dc[:, 2] = 0.0            # unit(0) = 0
        elif case == "nan":
            f[0, 1, 4] = np.nan
        elif case == "inf":
            f[1, 0, 9] = np.inf
        terms = _frame_terms(Dc, u, kd)
        with np.errstate(invalid="ignore", over="ignore"):
            ref = _velocity_single(f, Dc[:, None], c, ct, kd,
                                   (terms[0][:, None], terms[1][:, None],
                                    terms[2], terms[3]))
            out = law(f, terms, np.empty((2, n, B)))
        np.testing.assert_array_equal(out, ref, err_msg=case)
        assert fallbacks == ([1] if fallback else []), case
    # the short last block of a run
    f = rng.normal(size=(2, 3, B))
    terms = _frame_terms(D, u, kd)
    ref = _velocity_single(f, D[:, None], c, ct, kd,
                           (terms[0][:, None], terms[1][:, None], terms[2],
                            terms[3]))
    np.testing.assert_array_equal(law(f, terms, np.empty((2, 3, B))), ref)


def test_law_tick_is_bitwise_the_law_including_degenerate_members(count_calls):
    # reference: models.fixture._velocity_single on the tick's (2, B) forces
    # (what the generic tick loop computes without the tick law); the
    # degenerate members go through it, the regular ones must not
    import importlib

    sim = importlib.import_module("models.simulate.fast")
    fallbacks = count_calls(sim, "_velocity_single", _velocity_single)
    rng = np.random.default_rng(17)
    B = 24
    c, ct, kd = rng.uniform(0.1, 5, B), rng.uniform(0, 1, B), rng.uniform(0, 0.99, B)
    law = sim._LawTick(B, c, ct, kd)
    D = rng.normal(size=(2, B))
    for case, fallback in (("regular", False), ("zero force", True),
                           ("zero direction", False), ("nan", True),
                           ("inf", True), ("D_g below its guard", True),
                           ("same terms again", False)):
        fallbacks.clear()
        f = rng.normal(size=(2, B)) * 10 ** rng.uniform(-3, 3, B)
        u = rng.normal(size=(2, B)) * 10 ** rng.uniform(-6, 2, B)
        Dc = D.copy()
        if case == "zero force":
            f[:, 5] = 0.0
        elif case == "zero direction":
            Dc[:, 2] = 0.0
        elif case == "nan":
            f[0, 4] = np.nan
        elif case == "inf":
            f[1, 9] = np.inf
        elif case == "D_g below its guard":  # f normal to D, u ~ 0: the
            # law's zero test (2 eps ||f|| ((1 - k_d) + k_d ||u||)) sets D_g = 0
            f[:, 3] = (-Dc[1, 3], Dc[0, 3])
            u[:, 3] = 1e-20
        if case != "same terms again":  # the cached max of the last terms
            terms = _frame_terms(Dc, u, kd)
        with np.errstate(invalid="ignore", over="ignore"):
            ref = _velocity_single(f, Dc, c, ct, kd, terms)
            out = law(f, terms)
        np.testing.assert_array_equal(out, ref, err_msg=case)
        assert fallbacks == ([1] if fallback else []), case
    # a new array each tick (the servo delay line keeps the last d)
    assert law(f, terms) is not law(f, terms)


def test_boolean_batch_tests_are_all_and_any():
    import importlib

    sim = importlib.import_module("models.simulate.fast")
    rng = np.random.default_rng(2)
    for n in (0, 1, 2, 7, 24, 400):
        for p in (0.0, 0.5, 0.97, 1.0):
            x = rng.uniform(size=(2, n))
            for m in (x < p, (x < p) & (x > 0.01), ~(x < p), (x < p)[:, ::2]):
                assert sim._all(m) is bool(m.all()), (n, p)
                assert sim._any(m) is bool(m.any()), (n, p)


def test_batch_split_over_processes_is_bitwise_the_single_batch():
    # reference: the same batch in this process (members are independent);
    # 3 seeds over 2 processes puts a single member in one chunk (the
    # padded metrics path)
    from concurrent.futures import ProcessPoolExecutor

    from bench.simulation import _simulate_split
    from models.simulate.results import _results_equal

    kw = dict(duration=0.5, progress=False, k_d=0.08)
    for seeds in (np.arange(5), np.arange(10, 13)):
        one = simulate("path", "human", seed=seeds, **kw)
        with ProcessPoolExecutor(2) as pool:
            split = _simulate_split(pool, 2, "path", "human", seeds, **kw)
        assert split.batch_shape == one.batch_shape
        for attr in ("time", "states", "tool", "forces", "errors", "diverged",
                     "divergence_time"):
            np.testing.assert_array_equal(getattr(split, attr),
                                          getattr(one, attr), err_msg=attr)
        for key in one.metrics:
            np.testing.assert_array_equal(split.metrics[key], one.metrics[key])
        np.testing.assert_array_equal(split.params["seed"], seeds)
        assert _results_equal(split, one)
        # ... and the comparison can fail
        other = simulate("path", "human", seed=seeds + 1, **kw)
        assert not _results_equal(other, one)


def test_benchmark_simulation_contract():
    # contract only (keys, agreement); timings belong to the benchmark run
    from bench.simulation import benchmark_simulation

    out = benchmark_simulation(3, n_baseline=1, duration=0.2, repeat=1,
                               workers=2)
    for key in ("sim_steps_per_s", "sim_steps_per_s_1proc",
                "sim_steps_per_s_2proc", "sim_baseline_steps_per_s",
                "sim_speedup", "sim_speedup_1proc", "sim_cpu_steps_per_s_1proc",
                "sim_baseline_cpu_steps_per_s", "sim_cpu_speedup_1proc",
                "batch_seconds", "batch_seconds_1proc", "batch_seconds_2proc",
                "baseline_seconds", "load_average", "load_average_start"):
        assert isinstance(out[key], float) and math.isfinite(out[key]), key
    assert out["max_position_difference_m"] == 0.0  # batch == scalar loop
    assert out["split_bitwise_equal"] is True
    assert out["sim_config"] in ("1 process", "2 processes")
    best = max(out["sim_steps_per_s_1proc"], out["sim_steps_per_s_2proc"])
    assert out["sim_steps_per_s"] == best
    assert out["sim_speedup"] == pytest.approx(
        out["sim_steps_per_s"] / out["sim_baseline_steps_per_s"], rel=1e-12)
    assert out["n_ticks"] == 60 and out["workers"] == 2
    one = benchmark_simulation(2, n_baseline=1, duration=0.05, repeat=1,
                               workers=1)
    assert one["sim_config"] == "1 process" and "split_bitwise_equal" not in one
    with pytest.raises(ValueError, match="workers=0"):
        benchmark_simulation(2, workers=0)


def test_sine_closest_is_bitwise_sinepath_solve():
    # reference: models.tasks.SinePath._solve (itself tested against brute
    # force in tests/test_tasks.py); cases that take its rarer branches
    import importlib

    sim = importlib.import_module("models.simulate.fast")
    g = SinePath()
    tol = sim._TOL_FACTOR * g.wavelength
    sc = sim._SineClosest(g, tol)
    rng = np.random.default_rng(11)
    B = 400
    px = rng.uniform(0.0, 0.07, B)
    on = g.amplitude * np.sin(g.wavenumber * px)
    cases = {
        "near, good guess": (1e-4, 1e-6),       # every member converges together
        "near, poor guess": (1e-4, 3e-3),       # members converge at different steps
        "mixed distances": (3e-4, 1e-3),
        "far (no certificate)": (4e-3, 1e-3),   # falls back to SinePath._solve
    }
    for name, (off, gerr) in cases.items():
        py = on + rng.normal(0, off, B)
        guess = px + rng.normal(0, gerr, B)
        ref = g._solve(px, py, guess, tol)
        out = sc(px, py, guess)
        for a, b in zip(out, ref):
            np.testing.assert_array_equal(a, b, err_msg=name)


def test_sine_closest_iteration_is_bitwise_sinepath_halley():
    # the safeguarded Halley iteration itself against SinePath._halley, from
    # starts anywhere in wide brackets (bisection steps, members converging
    # at different steps) and with too few iterations (the final sine and
    # cosine recomputed, not extrapolated)
    import importlib

    sim = importlib.import_module("models.simulate.fast")
    g = SinePath()
    tol = sim._TOL_FACTOR * g.wavelength
    rng = np.random.default_rng(5)
    B = 300
    px = rng.uniform(0.0, 0.07, B)
    py = g.amplitude * np.sin(g.wavenumber * px) + rng.normal(0, 2e-4, B)
    root = g._solve(px, py, px.copy(), tol)[0]
    for max_iter in (1, 2, 3, 100):
        sc = sim._SineClosest(g, tol, max_iter=max_iter)
        a = root - rng.uniform(0, 2e-3, B)
        b = root + rng.uniform(0, 2e-3, B)
        x = a + (b - a) * rng.uniform(0, 1, B)
        sx, cx = np.sin(g.wavenumber * x), np.cos(g.wavenumber * x)
        with np.errstate(divide="ignore", invalid="ignore"):
            ref = g._halley(px, py, a.copy(), b.copy(), x, tol, (sx, cx),
                            max_iter)
            out = sc._halley(px, py, a.copy(), b.copy(), x, sx, cx)
        for u, v in zip(out, ref):
            np.testing.assert_array_equal(u, v, err_msg=f"max_iter={max_iter}")


def test_metrics_shortcuts_are_bitwise_the_masked_formulas():
    # reference: the masked formulas of models.simulate.results._metrics
    # (every record valid when no member stops), written out here, and the
    # unchunked geometry calls of models.tasks
    import importlib

    sim = importlib.import_module("models.simulate.results")
    g = SinePath()
    rng = np.random.default_rng(3)
    s = np.cumsum(rng.uniform(0, 3e-4, (101, 4)), axis=0)
    np.testing.assert_array_equal(sim._arc_increments(g, s, 2),
                                  np.abs(g.arc_increments(s, 2)))
    np.testing.assert_array_equal(sim._simpson_panels(g, s * 40),
                                  g.simpson_panels(s * 40))
    assert g.simpson_panels(s * 40).max() > 1
    for seeds in ([1, 2, 3], 4):
        r = simulate("path", "human", seed=seeds, duration=1.0, progress=False)
        e = np.abs(r.errors).reshape(r.errors.shape[0], -1)
        if e.shape[1] == 1:
            e = np.concatenate([e, e], axis=1)  # as _metrics pads one member
        n, B = e.shape
        rows = np.arange(n)[:, None]
        valid = rows <= np.full(B, n - 1)[None, :]
        cnt = valid.sum(axis=0)
        ev = np.where(valid, e, 0.0)
        q = np.floor(0.75 * np.full(B, n - 1)).astype(int)
        late = np.where((rows >= q[None, :]) & valid, e, 0.0).max(axis=0)
        early_end = np.ceil(0.25 * np.full(B, n - 1)).astype(int)
        early = np.where(rows <= early_end[None, :], e, 0.0).max(axis=0)
        m = {k: np.atleast_1d(v) for k, v in r.metrics.items()}
        k = m["mean_error"].size
        np.testing.assert_array_equal(m["mean_error"], (ev.sum(axis=0) / cnt)[:k])
        np.testing.assert_array_equal(m["rms_error"],
                                      np.sqrt((ev * ev).sum(axis=0) / cnt)[:k])
        np.testing.assert_array_equal(m["max_error"], ev.max(axis=0)[:k])
        np.testing.assert_array_equal(m["growth"],
                                      (late / np.maximum(early, 1e-15))[:k])


def test_public_names_stay_importable_from_models_simulate():
    # the layout moved the figures to analysis.plotting and the benchmark to
    # bench.simulation; the names of the public API stay where they were
    import importlib

    import analysis.plotting
    import bench.simulation
    import models
    from models.simulate import paper

    sim = importlib.import_module("models.simulate")
    assert sim.plot_path is analysis.plotting.plot_path
    assert sim.plot_rcm_views is analysis.plotting.plot_rcm_views
    assert sim.benchmark_simulation is bench.simulation.benchmark_simulation
    assert models.benchmark_simulation is bench.simulation.benchmark_simulation
    assert sim.paper_path_trials is paper.paper_path_trials
    for name in sim.__all__:
        assert getattr(sim, name) is not None, name
    with pytest.raises(AttributeError, match="no_such_name"):
        sim.no_such_name


def test_simulate_package_modules_import_and_the_package_is_the_simulator():
    # models/__init__ bound models.simulate to the function, which hid the
    # package: "import models.simulate.run as run" raised ImportError
    # ("cannot import name 'run' from 'simulate'"), and the loop modules'
    # documented switch models.simulate.run._FAST_PATH was unreachable
    import importlib

    import models
    import models.simulate.run as run
    from models import simulate as exported

    assert run is importlib.import_module("models.simulate.run")
    assert models.simulate.run is run and isinstance(run._FAST_PATH, bool)
    # the exported name still runs the simulator: same result as the function
    a = exported("path", "perfect", duration=0.1)
    b = run.simulate("path", "perfect", duration=0.1)
    assert isinstance(a, SimulationResult)
    assert np.array_equal(a.errors, b.errors) and np.array_equal(a.tool, b.tool)
