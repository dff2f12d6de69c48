"""Tests of analysis/gainmap.py: gain maps, spectral radius engines, files
(the certified dominant-root route is tested in tests/test_dominant_route.py).

References: closed forms of the canonical model (brief) for the delay-free
loop ``e[k+1] = (1 - T a) e[k]`` and the one-tick servo delay
``z^2 - z + T a`` (times the cone's rotation factor); independent per-point eigenvalues of
``symbolic.plant_arrays`` for the certified polynomial engine and the
timing axes; ``analysis.stability.stable_kd_intervals`` called directly for
the boundary.  Nothing is compared with stored output of the code under test.
"""

import json
import math
import os
import tracemalloc

import matplotlib.pyplot as plt
import numpy as np
import pytest

from analysis.gainmap import (
    AXES,
    GainMap,
    convergence_time,
    gain_map,
    loop_spectral_radius,
    parameter_unit,
    plot_gain_map,
    save_gain_map,
    shared_time_range,
)
from analysis.io import atomic_write
from analysis.stability import stable_kd_intervals
from models.params import PIXELS_PER_METRE, SERVO_PERIOD, paper_design
from symbolic import plant_arrays

from _programs import program

T = SERVO_PERIOD
NO_DELAY = dict(servo_delay=0.0, sensor_period=T, sensor_latency=0.0)


def _eig_rho(task, user, **kw):
    """Independent reference: eigenvalues of plant_arrays point by point."""
    A = plant_arrays(task, user, **kw).A
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


def _loop_gain_path(force, k_d, c=0.004, c_tau=0.3, s=PIXELS_PER_METRE):
    # canonical model: a = c (1 - c_tau) F s k_d / (1 - k_d)  (1/s)
    return c * (1 - c_tau) * force * s * k_d / (1 - k_d)


# ------------------------------------------------------------ closed forms
@pytest.mark.parametrize("method", ["eigvals", "polynomial"])
def test_delay_free_loop_matches_closed_form(method):
    # e[k+1] = (1 - T a) e[k]: rho = |1 - T a|, stable iff 0 < T a < 2,
    # i.e. k_d < G/(1+G) with G = 2/(T c (1 - c_tau) F s).
    m = gain_map("path", "perfect", x=("force", 0.5, 3.0, 7), y=("k_d", 0.0, 0.95, 11),
                 method=method, **NO_DELAY)
    F, K = np.meshgrid(m.x, m.y)
    rho_ref = np.abs(1.0 - T * _loop_gain_path(F, K))
    np.testing.assert_allclose(m.spectral_radius, rho_ref, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(m.stable, rho_ref < 1)
    G = 2.0 / (T * 0.004 * 0.7 * m.x * PIXELS_PER_METRE)
    for (xv, pieces), g in zip(m.boundary, G):
        assert len(pieces) == 1
        lo, hi = pieces[0]
        assert lo == 0.0
        assert hi == pytest.approx(g / (1 + g), abs=1e-9)  # stability's tolerance


@pytest.mark.parametrize("method", ["eigvals", "polynomial"])
def test_one_tick_delay_matches_quadratic_roots(method):
    # RCM, perfect user, one tick of servo delay (paper defaults):
    # z^2 - z + T a kappa(1) = 0 with a = c (1 - c_tau) F g = 5 F g (c_tau = 0)
    # and the rotating error frame's kappa(1) = (sin(2 alpha) - sin(alpha)) /
    # alpha, alpha = c F T (hand derivation in
    # tests/test_symbolic_rotating_frame.py).
    m = gain_map("rcm", "perfect", x=("force", 0.05, 0.4, 6), y=("k_d", 0.5, 0.999, 9),
                 method=method)
    F, K = np.meshgrid(m.x, m.y)
    alpha = 5.0 * F * T
    Ta = T * 5.0 * F * K / (1 - K) * (np.sin(2 * alpha) - np.sin(alpha)) / alpha
    disc = np.sqrt((1 - 4 * Ta).astype(complex))
    rho_ref = np.maximum(np.abs((1 + disc) / 2), np.abs((1 - disc) / 2))
    np.testing.assert_allclose(m.spectral_radius, rho_ref, rtol=0, atol=1e-9)
    # stable iff T a kappa(1) < 1 (product of the roots)
    np.testing.assert_array_equal(m.stable, Ta < 1)


def test_convergence_time_definition():
    # rho ** (t / step) = 1/100  <=>  t = step ln 100 / -ln rho
    rho = np.array([0.0, 0.1, 0.5, 0.99, 1.0, 1.5])
    t = convergence_time(rho, 0.01)
    assert t[0] == 0.0 and np.isinf(t[4]) and np.isinf(t[5])
    np.testing.assert_allclose(rho[1:4] ** (t[1:4] / 0.01), 0.01, rtol=1e-12)
    assert float(convergence_time(0.1, 0.01)) == pytest.approx(0.02, rel=1e-14)


def test_map_convergence_time_uses_the_frame_period():
    # path defaults are lifted to the 30 Hz camera: the step is 1/30 s
    m = gain_map("path", "perfect", x=("force", 1.0, 2.0, 2), y=("k_d", 0.05, 0.1, 2),
                 boundary=False)
    np.testing.assert_allclose(m.step_s, 1 / 30, rtol=1e-15)
    np.testing.assert_allclose(
        m.convergence_time_s, (1 / 30) * math.log(100) / -np.log(m.spectral_radius))


@pytest.mark.parametrize("y", [("k_d", 0.0, 0.99, 7), ("sensor_period", 1 / 500, 1 / 50, 4)])
def test_map_convergence_time_cell_by_cell(y):
    # every cell against the definition t = step ln 100 / -ln rho (libm's log
    # per cell) where the verdict is stable, inf elsewhere: the k_d = 0 row
    # (rho = 1 exactly), unstable cells, and a timing axis whose groups have
    # their own step (the sensor period)
    m = gain_map("path", "perfect", x=("force", 0.5, 30.0, 5), y=y, boundary=False)
    assert (~m.stable).any() and m.stable.any()
    if y[0] == "sensor_period":
        assert np.unique(m.step_s).size == 4
    for t, r, st, dt in zip(m.convergence_time_s.ravel(), m.spectral_radius.ravel(),
                            m.stable.ravel(), m.step_s.ravel()):
        if st and 0.0 < r < 1.0:
            assert t == pytest.approx(dt * math.log(100.0) / -math.log(r), rel=1e-14)
        else:
            assert t == (0.0 if st and r == 0.0 else math.inf)
    for a in (m.stable, m.proved, m.spectral_radius, m.convergence_time_s, m.step_s):
        assert not a.flags.writeable


# -------------------------------------------- certified polynomial engine
@pytest.mark.parametrize("task,user,kw,shape", [
    # n = 47 (45-tick human delay), sparse polynomial
    ("rcm", "human", {}, (10, 12)),
    # n = 6: the benchmark timing (2-tick servo, 3-tick sensor delay)
    ("path", "perfect", dict(servo_delay=2 * T, sensor_period=T, sensor_latency=3 * T),
     (25, 30)),
    # lifted (N = 10) perfect user: closed form with zero roots stripped
    ("path", "perfect", dict(servo_delay=3 * T), (20, 20)),
])
def test_polynomial_engine_agrees_with_eigvals(task, user, kw, shape):
    p = paper_design(task, user)
    F = np.linspace(0.3, 3.0, shape[1])[None, :] * p["force"]
    K = np.linspace(0.0, 0.999 if task == "rcm" else 0.5, shape[0])[:, None]
    rho, _ = loop_spectral_radius(task, user, method="polynomial", force=F, k_d=K, **kw)
    ref = _eig_rho(task, user, **{**p, **kw, "force": F, "k_d": K})
    # certified to 1e-9 max(1, rho); eigvals is backward stable (~1e-13 here)
    np.testing.assert_allclose(rho, ref, rtol=0, atol=2e-9 * max(1.0, ref.max()))


def test_polynomial_engine_with_human_gain_and_c_tau_axes():
    # two coefficients vary independently (a and h): a genuine 2-D family
    c_tau = np.linspace(0.05, 0.95, 9)[None, :]
    Kh = np.linspace(0.0, 2.0, 8)[:, None]
    rho, _ = loop_spectral_radius("rcm", "human", method="polynomial",
                                  c_tau=c_tau, human_gain=Kh, human_delay=0.05)
    ref = _eig_rho("rcm", "human", **{**paper_design("rcm", "human"), "c_tau": c_tau,
                                      "human_gain": Kh, "human_delay": 0.05})
    np.testing.assert_allclose(rho, ref, rtol=0, atol=2e-9 * max(1.0, ref.max()))


def test_eigvals_result_independent_of_chunking():
    kw = dict(x=("force", 0.5, 3.0, 13), y=("k_d", 0.0, 0.4, 11), method="eigvals",
              boundary=False)
    a = gain_map("path", "perfect", chunk_cells=7, **kw)
    b = gain_map("path", "perfect", chunk_cells=10**6, **kw)
    np.testing.assert_array_equal(a.spectral_radius, b.spectral_radius)


def test_chunking_bounds_memory():
    # 20 000 cells of an 11-state model: the stacked A alone would be
    # 20 000 * 11 * 11 * 8 B = 19 MB (plus eigvals work space); in chunks of
    # 500 cells the peak stays at a few MB.
    kw = dict(servo_delay=4 * T, sensor_period=T, sensor_latency=6 * T)
    gain_map("path", "perfect", x=("force", 0.5, 3.0, 5), y=("k_d", 0.0, 0.4, 5),
             method="eigvals", boundary=False, **kw)  # warm caches
    tracemalloc.start()
    try:
        m = gain_map("path", "perfect", x=("force", 0.5, 3.0, 200),
                     y=("k_d", 0.0, 0.4, 100), method="eigvals", chunk_cells=500,
                     boundary=False, **kw)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert m.shape == (100, 200)
    assert peak < 8e6


# ------------------------------------------------------------- timing axes
def test_servo_delay_axis_snaps_to_whole_ticks():
    m = gain_map("path", "perfect", x=("servo_delay", 0.0, 0.021, 50),
                 y=("k_d", 0.02, 0.3, 4), boundary=False, sensor_period=T,
                 sensor_latency=0.0)
    ticks = m.x / T
    np.testing.assert_allclose(ticks, np.arange(7), atol=1e-9)  # 0 .. 6 ticks
    for j, d in enumerate(m.x):
        ref = _eig_rho("path", "perfect", **{**paper_design("path", "perfect"),
                                             "servo_delay": d, "sensor_period": T,
                                             "sensor_latency": 0.0, "k_d": m.y})
        np.testing.assert_allclose(m.spectral_radius[:, j], ref, atol=1e-9)


def test_servo_period_axis_holds_tick_counts():
    # delays stay 1 servo tick, 10 ticks per frame, 1 frame latency
    m = gain_map("path", "perfect", x=("servo_period", 1 / 600, 1 / 100, 3),
                 y=("k_d", 0.05, 0.2, 3), boundary=False)
    for j, Tj in enumerate(m.x):
        ref = _eig_rho("path", "perfect", **{
            **paper_design("path", "perfect"), "servo_period": Tj, "servo_delay": Tj,
            "sensor_period": 10 * Tj, "sensor_latency": 10 * Tj, "k_d": m.y})
        np.testing.assert_allclose(m.spectral_radius[:, j], ref, atol=1e-12)
        np.testing.assert_allclose(m.step_s[:, j], 10 * Tj)
    assert "servo_delay_ticks=1" in m.method


def test_human_delay_axis_boundary_is_an_enumeration():
    m = gain_map("rcm", "human", x=("k_d", 0.5, 0.99, 3),
                 y=("human_delay", 0.0, 0.1, 6))
    assert "enumeration" in m.boundary_method
    assert all(np.isclose(v / T, round(v / T)) for v in m.y)


# ---------------------------------------------------------------- boundary
@pytest.mark.parametrize("task,user", [("path", "perfect"), ("rcm", "human")])
def test_force_kd_boundary_matches_direct_stability(task, user):
    F0 = paper_design(task, user)["force"]
    m = gain_map(task, user, x=("force", 0.5 * F0, 2.0 * F0, 4), y=("k_d", 0.0, 0.99, 3),
                 method="eigvals")
    for xv, pieces in m.boundary[1:3]:
        p = paper_design(task, user)
        p.pop("k_d")
        p["force"] = xv
        ref = stable_kd_intervals(task, user, **p).intervals
        assert len(pieces) == len(ref)
        np.testing.assert_allclose(np.array(pieces), np.array(ref), atol=1e-9)


def test_force_boundary_on_kd_axis_matches_direct_stability():
    from analysis.stability import stable_intervals

    m = gain_map("path", "perfect", x=("k_d", 0.04, 0.2, 3), y=("force", 0.5, 8.0, 4),
                 method="eigvals")
    for xv, pieces in m.boundary:
        ref = stable_intervals("force", "path", "perfect", k_d=xv).intervals
        np.testing.assert_allclose(np.array(pieces), np.array(ref), rtol=1e-9)


def test_boundary_agrees_with_cells():
    m = gain_map("path", "human", x=("force", 1.0, 4.0, 5), y=("k_d", 0.01, 0.4, 40),
                 method="eigvals")
    for j, (xv, pieces) in enumerate(m.boundary):
        inside = np.zeros(m.y.size, dtype=bool)
        for lo, hi in pieces:
            inside |= (m.y > lo) & (m.y < hi)
        np.testing.assert_array_equal(inside, m.stable[:, j])


# -------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs,match", [
    (dict(x=("kd", 0, 1, 3), y=("force", 1, 2, 3)), "x: name='kd'"),
    (dict(x=("k_d", 0, 1.2, 3), y=("force", 1, 2, 3)), "x: hi=1.2 is outside"),
    (dict(x=("k_d", 0.5, 0.1, 3), y=("force", 1, 2, 3)), "x: lo=0.5 must be below"),
    (dict(x=("k_d", 0, 0.5, 1), y=("force", 1, 2, 3)), "x: n=1 is outside"),
    (dict(x=("k_d", 0, 0.5, 3), y=("force", -1, 2, 3)), "y: lo=-1 is outside"),
    (dict(x=("k_d", 0, 0.5, 3), y=("k_d", 0, 0.4, 3)), "both 'k_d'"),
    (dict(x=("k_d", 0, 0.5, 3), y=("force", 1, 2)), "tuple"),
    (dict(x=("servo_period", 0.001, 0.01, 3), y=("servo_delay", 0, 0.01, 3)),
     "servo_period cannot be combined"),
    (dict(x=("k_d", 0, 0.5, 3), y=("servo_delay", 0.001, 0.002, 3)), "no whole multiple"),
])
def test_bad_axes_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gain_map("path", "perfect", **kwargs)


def test_unknown_or_duplicated_keywords_raise_type_error():
    with pytest.raises(TypeError, match="foo"):
        gain_map("path", "perfect", x=("k_d", 0, 0.5, 3), y=("force", 1, 2, 3), foo=1)
    with pytest.raises(TypeError, match="'k_d' is a map axis"):
        gain_map("path", "perfect", x=("k_d", 0, 0.5, 3), y=("force", 1, 2, 3), k_d=0.1)
    with pytest.raises(ValueError, match="c_tau=2"):
        gain_map("path", "perfect", x=("k_d", 0, 0.5, 3), y=("force", 1, 2, 3), c_tau=2.0)


def test_progress_callback_counts_every_cell():
    seen = []
    gain_map("path", "perfect", x=("force", 1, 2, 9), y=("k_d", 0, 0.3, 7),
             chunk_cells=10, progress=seen.append, boundary=False)
    assert sum(seen) == 63 and max(seen) <= 10


def test_axes_and_units():
    # every keyword of the linear model (issue 10: c, sensor_period,
    # error_scale and the arm keywords were refused)
    from analysis.stability import MODEL_KEYWORDS

    assert set(AXES) == set(MODEL_KEYWORDS)
    assert parameter_unit("force", "path") == "N"
    assert parameter_unit("human_gain", "rcm") == "N m/rad"
    assert parameter_unit("arm_damping", "path") == "N s/m"


def _frame_poly_rho(Ta):
    """Autonomous path, 30 Hz camera, one frame of latency, one servo tick:
    z^3 - z^2 + 9 T a z + T a (tests/test_gate.py); Jury: T a < sqrt(26) - 5."""
    return float(max(abs(np.roots([1, -1, 9 * Ta, Ta]))))


@pytest.mark.parametrize("x_name, lo, hi, a_of", [
    ("c", 0.001, 0.01, lambda v, g: _loop_gain_path(2.0, g / (1 + g), c=v)),
    ("error_scale", 5e3, 5e4, lambda v, g: _loop_gain_path(2.0, g / (1 + g), s=v)),
])
def test_c_and_error_scale_axes_against_the_frame_polynomial(x_name, lo, hi, a_of):
    m = gain_map("path", "perfect", x=(x_name, lo, hi, 5), y=("k_d", 0.0, 0.6, 7))
    for j, v in enumerate(m.x):
        for i, k in enumerate(m.y):
            Ta = T * a_of(v, k / (1 - k))
            assert m.spectral_radius[i, j] == pytest.approx(_frame_poly_rho(Ta), abs=1e-9)
        # boundary: T a = sqrt(26) - 5 -> g* and k_d* = g*/(1 + g*)
        g1 = (math.sqrt(26) - 5) / (T * a_of(v, 1.0))
        (b_lo, b_hi), = m.boundary[j][1]
        assert b_lo == 0.0 and b_hi == pytest.approx(g1 / (1 + g1), abs=1e-9)


def test_sensor_period_axis_keeps_the_latency_in_frames():
    # columns N = 1 and N = 10 ticks per frame, one frame of latency, one
    # servo tick: z^3 - z^2 + T a (e[k+1] = e[k] - T a e[k-2]) and the
    # frame polynomial
    m = gain_map("path", "perfect", x=("sensor_period", T, 10 * T, 10),
                 y=("k_d", 0.01, 0.3, 4))
    assert m.x == pytest.approx(T * np.arange(1, 11), rel=1e-12)
    for i, k in enumerate(m.y):
        Ta = T * _loop_gain_path(2.0, k)
        assert m.spectral_radius[i, 0] == pytest.approx(
            float(max(abs(np.roots([1, -1, 0, Ta])))), abs=1e-9)
        assert m.spectral_radius[i, -1] == pytest.approx(_frame_poly_rho(Ta), abs=1e-9)
    assert "latency held at 1 frames" in m.method
    with pytest.raises(ValueError, match="sensor_latency axis"):
        gain_map("path", "perfect", x=("sensor_period", T, 10 * T, 3),
                 y=("sensor_latency", 0, 0.1, 3))


def test_arm_axes_against_per_point_eigenvalues():
    kw = dict(arm_damping=6.45, arm_stiffness=135.0)
    m = gain_map("path", "human", x=("arm_mass", 0.0, 1.0, 3), y=("k_d", 0.02, 0.2, 3),
                 **kw)
    for j, M in enumerate(m.x):
        ref = _eig_rho("path", "human", **dict(paper_design("path", "human"),
                                               k_d=m.y, arm_mass=float(M), **kw))
        np.testing.assert_allclose(m.spectral_radius[:, j], ref, rtol=0, atol=1e-9)
        s = stable_kd_intervals("path", "human", arm_mass=float(M), **kw)
        assert m.boundary[j][1] == s.intervals
    # two arm axes: no exact boundary (analysis.stability does not scan them)
    m2 = gain_map("path", "human", x=("arm_mass", 0.0, 1.0, 2),
                  y=("arm_stiffness", 0.0, 300.0, 2), arm_damping=6.45)
    assert m2.boundary == () and "not available" in m2.boundary_method
    # the lever arm matters only with an arm: without one the map is flat
    m3 = gain_map("rcm", "human", x=("lever_arm", 0.05, 0.3, 3), y=("k_d", 0.0, 0.9, 3))
    np.testing.assert_array_equal(m3.spectral_radius,
                                  np.repeat(m3.spectral_radius[:, :1], 3, axis=1))


def test_unstable_design_point_is_reported_not_dropped():
    """Regression (issue 10): the star of an unstable (or off-map) design
    was silently dropped."""
    m = gain_map("path", "perfect", x=("force", 0.5, 6.0, 4), y=("c_tau", 0.0, 1.0, 4),
                 k_d=0.5)
    assert m.paper_point == (2.0, 0.3) and m.paper_point_in_map
    Ta = T * _loop_gain_path(2.0, 0.5)
    assert m.paper_point_spectral_radius == pytest.approx(_frame_poly_rho(Ta), rel=1e-9)
    assert not m.paper_point_stable and "UNSTABLE" in m.paper_point_warning()
    art = plot_gain_map(m)
    assert "UNSTABLE" in art["paper"].get_label()
    d = m.boundary_dict()
    assert d["paper_point_stable"] is False and d["paper_point_in_map"] is True
    # off the map: said on the figure
    m = gain_map("path", "perfect", x=("force", 0.5, 6.0, 4), y=("k_d", 0.0, 0.04, 4))
    assert not m.paper_point_in_map and m.paper_point_stable
    assert "outside the map" in m.paper_point_warning()
    art = plot_gain_map(m)
    assert art["paper"] is None
    assert any("outside the map" in t.get_text() for t in art["ax"].texts)
    # the defaults: the path's k_d 0.055 is on the default map and stable
    m = gain_map("path", "perfect", x=("force", 0.5, 6.0, 3), y=("k_d", 0.0, 0.4, 3))
    assert m.paper_point_in_map and m.paper_point_stable and m.paper_point_warning() is None


# ------------------------------------------------------------ plot, files
@pytest.fixture(scope="module")
def small_map():
    return gain_map("path", "human", x=("force", 1.0, 3.0, 6), y=("k_d", 0.0, 0.3, 8))


def test_result_is_frozen(small_map):
    assert isinstance(small_map, GainMap)
    with pytest.raises(AttributeError):
        small_map.x_name = "c"
    with pytest.raises(ValueError):
        small_map.stable[0, 0] = False


@pytest.mark.parametrize("quantity", ["convergence_time_s", "spectral_radius"])
def test_plot_returns_artists_with_units(small_map, quantity):
    art = plot_gain_map(small_map, quantity=quantity)
    ax = art["ax"]
    assert "(N)" in ax.get_xlabel() and "(1)" in ax.get_ylabel()
    assert art["colorbar"].ax.get_ylabel().endswith("(s)" if quantity.endswith("_s")
                                                     else "(per step)")
    assert art["boundary"], "the boundary curve is drawn"
    # paper design point: F = 2 N, k_d = 0.08 lies on this map
    px, py = art["paper"].get_data()
    assert (px[0], py[0]) == (2.0, 0.08)


def test_plot_rejects_unknown_quantity(small_map):
    with pytest.raises(ValueError, match="quantity='rho'"):
        plot_gain_map(small_map, quantity="rho")


def test_save_writes_png_csv_json(tmp_path, small_map):
    paths = save_gain_map(small_map, tmp_path / "maps", stem="m")
    assert sorted(os.listdir(tmp_path / "maps")) == ["m.csv", "m.png", "m_boundary.json"]
    with open(paths["png"], "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    rows = open(paths["csv"]).read().splitlines()
    assert rows[0].startswith("force [N],k_d [1],stable")
    assert len(rows) == 1 + small_map.stable.size
    vals = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    np.testing.assert_array_equal(vals[:, 3].reshape(small_map.shape),
                                  small_map.spectral_radius)
    data = json.load(open(paths["json"]))
    assert data["x_name"] == "force" and data["y_name"] == "k_d"
    assert [b["x"] for b in data["boundary"]] == list(small_map.x)
    assert data["boundary"][0]["pieces"] == [list(p) for p in small_map.boundary[0][1]]


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")

    def boom(fh):
        fh.write(b"partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(target, boom)
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["f.txt"]


# --------------------------------------------------------- scripts/gain_map
def test_gain_map_script_json_and_files(tmp_path, capsys):
    script = program("gain_map.py")
    rc = script.main(["--task", "path", "--user", "perfect", "--x", "force", "1", "3", "5",
                      "--y", "k_d", "0", "0.3", "4", "--out", str(tmp_path), "--json",
                      "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    obj = json.loads(out)  # exactly one JSON object
    assert obj["x_name"] == "force" and obj["y_name"] == "k_d"
    assert [b["x"] for b in obj["boundary"]] == [1.0, 1.5, 2.0, 2.5, 3.0]
    for b in obj["boundary"]:
        assert all(len(p) == 2 for p in b["pieces"])
    assert sorted(os.listdir(tmp_path)) == [
        "gain_map.manifest.json", "gain_map_path_perfect.csv", "gain_map_path_perfect.png",
        "gain_map_path_perfect_boundary.json"]  # the set's manifest (analysis.io)


def test_gain_map_script_n_sets_the_default_axes(tmp_path, capsys):
    # reference: the documented default axes, force over 0.25-3 x the
    # paper's force and k_d over [0, 0.4] on the path
    from models.params import paper_design

    script = program("gain_map.py")
    rc = script.main(["--task", "path", "--user", "perfect", "--n", "3", "--out",
                      str(tmp_path), "--json", "--no-progress"])
    assert rc == 0
    obj = json.loads(capsys.readouterr().out)
    F0 = paper_design("path", "perfect")["force"]
    assert [b["x"] for b in obj["boundary"]] == pytest.approx([0.25 * F0, 1.625 * F0, 3 * F0])
    with open(tmp_path / "gain_map_path_perfect.csv") as f:
        assert len(f.read().strip().splitlines()) == 1 + 9  # header, 3 x 3 cells


def test_gain_map_script_reports_an_unstable_design_point(tmp_path, capsys):
    # the paper's cone gain 0.5 on the path: spectral radius 1.9687 (frame
    # polynomial); axes c and error_scale, refused before issue 10
    script = program("gain_map.py")
    argv = ["--task", "path", "--user", "perfect", "--x", "c", "0.001", "0.01", "4",
            "--y", "error_scale", "5000", "50000", "4", "--k-d", "0.5",
            "--out", str(tmp_path), "--no-progress"]
    assert script.main(argv) == 0
    out = capsys.readouterr().out
    assert "WARNING: path/perfect: the design point (c = 0.004 m/(N s), " \
        "error_scale = 22360.7 1/m) is UNSTABLE (spectral radius 1.969)" in out
    assert script.main(argv + ["--json"]) == 0
    cap = capsys.readouterr()
    obj = json.loads(cap.out)
    assert obj["paper_point_stable"] is False and obj["paper_point_in_map"] is True
    assert obj["paper_point_spectral_radius"] == pytest.approx(
        _frame_poly_rho(T * _loop_gain_path(2.0, 0.5)), rel=1e-9)
    assert "warning" in cap.err and "UNSTABLE" in cap.err


def test_gain_map_script_several_maps_keyed(tmp_path, capsys):
    script = program("gain_map.py")
    rc = script.main(["--task", "rcm", "--x", "force", "0.1", "0.3", "3",
                      "--y", "k_d", "0.5", "0.99", "3", "--out", str(tmp_path), "--json",
                      "--no-progress"])
    assert rc == 0
    obj = json.loads(capsys.readouterr().out)
    assert sorted(obj["maps"]) == ["rcm_human", "rcm_perfect"]
    assert obj["maps"]["rcm_human"]["y_name"] == "k_d"


@pytest.mark.parametrize("argv,option", [
    (["--x", "kd", "0", "1", "3"], "--x"),
    (["--y", "k_d", "0", "1.5", "3"], "--y"),
    (["--x", "force", "a", "2", "3"], "--x"),
    (["--c-tau", "2"], "--c-tau"),
    (["--servo-delay", "0.001"], "--servo-delay"),
    (["--k-d", "0.1"], "--k-d"),  # k_d is the default y axis
    (["--task", "banana"], "--task"),
    (["--n", "1"], "--n"),
])
def test_gain_map_script_bad_options_exit_2(argv, option, capsys, tmp_path):
    script = program("gain_map.py")
    with pytest.raises(SystemExit) as exc:
        script.main(argv + ["--out", str(tmp_path), "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert option in err
    assert os.listdir(tmp_path) == []  # nothing written


@pytest.mark.slow
def test_gain_map_script_runs_from_the_command_line(tmp_path):
    import subprocess
    import sys

    path = os.path.join(os.path.dirname(__file__), os.pardir, "scripts", "gain_map.py")
    res = subprocess.run(
        [sys.executable, path, "--task", "path", "--user", "human", "--x", "force", "1",
         "3", "2", "--y", "k_d", "0", "0.2", "2", "--out", str(tmp_path), "--json"],
        capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["x_name"] == "force"


@pytest.mark.slow
def test_gain_map_script_workers_give_the_same_maps(tmp_path, capsys):
    # Several maps run on a process pool by default; one worker runs them in
    # this process.  The files and the boundary must not depend on it.
    script = program("gain_map.py")
    argv = ["--task", "rcm", "--x", "force", "0.1", "0.3", "3",
            "--y", "k_d", "0.5", "0.99", "3", "--json", "--no-progress"]
    outs = []
    for workers, sub in (("1", "a"), ("2", "b")):
        assert script.main(argv + ["--workers", workers, "--out", str(tmp_path / sub)]) == 0
        obj = json.loads(capsys.readouterr().out)
        for m in obj["maps"].values():
            m.pop("seconds"), m.pop("files")
        outs.append(obj)
    assert outs[0] == outs[1]
    for name in ("gain_map_rcm_human.csv", "gain_map_rcm_perfect.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    with pytest.raises(SystemExit) as exc:
        script.main(argv + ["--workers", "0", "--out", str(tmp_path / "c")])
    assert exc.value.code == 2
    assert "--workers=0" in capsys.readouterr().err


def test_gain_map_with_the_operator_arm():
    # reference: analysis.stability.stable_kd_intervals with the same arm
    # keywords, and the eigenvalues of symbolic.closed_loop at one cell
    import symbolic
    from analysis import stable_kd_intervals
    from analysis.gainmap import gain_map
    from models.params import paper_design

    arm = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)
    m = gain_map("path", "human", x=("force", 1.0, 4.0, 4), y=("k_d", 0.01, 0.4, 6), **arm)
    for xv, pieces in m.boundary:
        ref = stable_kd_intervals("path", "human", force=xv, **arm).intervals
        assert len(pieces) == len(ref) == 1
        np.testing.assert_allclose(pieces, ref, rtol=0, atol=1e-9)
    p = dict(paper_design("path", "human"), force=float(m.x[1]), k_d=float(m.y[2]), **arm)
    rho = max(abs(symbolic.closed_loop("path", "human", **p).poles()))
    assert m.spectral_radius[2, 1] == pytest.approx(rho, abs=1e-9)
    plain = gain_map("path", "human", x=("force", 1.0, 4.0, 4), y=("k_d", 0.01, 0.4, 6))
    assert np.abs(plain.spectral_radius - m.spectral_radius).max() > 1e-3
    assert m.fixed["arm_mass"] == 0.554
    # the cone with the arm: no stable cell, no stable piece
    cone = gain_map("rcm", "human", x=("force", 0.1, 0.4, 3), y=("k_d", 0.0, 0.99, 4), **arm)
    assert not cone.stable.any() and all(b == () for _, b in cone.boundary)


# ------------------------------------------------- figure honesty (issue 10)
def test_legend_names_the_grey_unstable_region_and_t100(small_map):
    art = plot_gain_map(small_map)
    texts = [t.get_text() for t in art["ax"].get_legend().get_texts()]
    assert any(t.startswith("unstable") for t in texts)
    assert "100-fold" in art["colorbar"].ax.get_ylabel()
    plt.close("all")


def test_logit_axis_puts_the_cone_boundary_inside_the_map():
    """Regression: the cone's boundary 0.9967 was a hairline at the top edge."""
    m = gain_map("rcm", "perfect", x=("force", 0.1, 0.3, 3), y=("k_d", 0.01, 0.9999, 20),
                 y_spacing="logit")
    lg = np.log(m.y / (1 - m.y))
    np.testing.assert_allclose(np.diff(lg), np.diff(lg)[0], rtol=1e-9)
    assert m.y[0] == 0.01 and m.y[-1] == 0.9999
    # z^2 - z + T a = 0: the boundary at 0.2 N m is k_d = 300/301 (T a = 1)
    assert m.x[1] == pytest.approx(0.2)
    assert m.boundary[1][1][0][1] == pytest.approx(300 / 301, abs=1e-5)
    # several rows on each side of it (a linear grid of 20 over [0, 0.9995]
    # has none between 0.95 and 0.9995)
    assert np.sum((m.y > 0.99) & (m.y < 300 / 301)) >= 2
    assert np.sum(m.y > 300 / 301) >= 2
    art = plot_gain_map(m)
    assert art["ax"].get_yscale() == "logit"
    plt.close("all")
    with pytest.raises(ValueError, match="y_spacing='logit'"):
        gain_map("rcm", "perfect", x=("force", 0.1, 0.4, 3), y=("k_d", 0.0, 0.9, 4),
                 y_spacing="logit")
    with pytest.raises(ValueError, match="y_spacing"):
        gain_map("rcm", "perfect", x=("force", 0.1, 0.4, 3), y=("k_d", 0.1, 0.9, 4),
                 y_spacing="log")


def test_custom_map_does_not_call_its_star_the_paper_design():
    m = gain_map("path", "human", x=("human_gain", 100.0, 500.0, 3),
                 y=("k_d", 0.02, 0.12, 3), force=3.0)
    assert m.off_design == {"force": 3.0}
    art = plot_gain_map(m)
    label = art["paper"].get_label()
    assert "paper design" not in label and "force=3 N" in label
    plt.close("all")


def test_shared_time_range_spans_every_map(small_map):
    other = gain_map("rcm", "perfect", x=("force", 0.1, 0.4, 3), y=("k_d", 0.1, 0.9, 3))
    lo, hi = shared_time_range([small_map, other])
    for m in (small_map, other):
        t = m.convergence_time_s[m.stable]
        assert lo <= t.min() and t.max() <= hi
    art = plot_gain_map(other, t_range=(lo, hi))
    assert (art["mesh"].norm.vmin, art["mesh"].norm.vmax) == (lo, hi)
    plt.close("all")
    with pytest.raises(ValueError, match="t_range"):
        plot_gain_map(other, t_range=(1.0, 0.5))
