"""Margins (analysis.margins) against closed forms, python-control and
closed-loop eigenvalues.

Closed forms (scalar loop ``L(z) = T a z^{-d} / (z - 1)``, the cone with a
perfect user, ``N = 1``; derivations in the comments of each test):
* gain margin ``2 sin(pi / (2 (2 d + 1))) / (T a)``;
* gain crossover ``|L| = 1`` at ``w_c = 2 arcsin(T a / 2)`` and
  ``angle L = -(d + 1/2) w - pi/2``, so ``PM = 90 deg - (d + 1/2) w_c``;
* ``k`` extra samples of delay are stable iff
  ``T a < 2 sin(pi / (2 (2 (d + k) + 1)))``;
* d = 0 disk margin: ``|S - 1/2| = |z - (1 + T a)| / (2 |z - (1 - T a)|)`` is
  largest at ``z = -1``, ``alpha = 2 (2 - T a) / (2 + T a)``.
"""

import functools
import math

import control
import numpy as np
import pytest

import symbolic
from analysis._common import _spectral_radius
from analysis.margins import margins, nyquist_frequency_gain_margin, nyquist_gain_margin
from models.params import paper_design

T = 1.0 / 300.0
C, F = 5.0, 0.2  # the cone's defaults: T a = T c F g


def _kd_for_Ta(Ta, d):
    """k_d whose per-tick loop gain is Ta for a cone with d ticks of servo
    delay (N = 1, L = 0): T a kappa(d) = Ta, with the rotating error frame's
    kappa(d) = (sin((d + 1) alpha) - sin(d alpha)) / alpha, alpha = C F T
    (hand derivation in tests/test_symbolic_rotating_frame.py)."""
    alpha = C * F * T
    kappa = (math.sin((d + 1) * alpha) - math.sin(d * alpha)) / alpha
    g = Ta / (T * C * F * kappa)
    return g / (1.0 + g)


# python-control evaluates L at its pole z = 1 (a real-axis "crossing" at w = 0)
@pytest.mark.filterwarnings("ignore:divide by zero encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_gain_margin_nyquist_frequency_crossing_control_0_10_2():
    # L = T a / (z - 1) goes unstable through z = -1 at T a = 2 (closed form)
    Ta, dt = 0.5, 0.01
    L = control.tf([Ta], [1.0, -1.0], dt)
    gm_control = control.stability_margins(L)[0]
    if math.isfinite(gm_control):  # fixed upstream: the bug is gone
        pytest.skip(f"python-control {control.__version__} finds the z = -1 crossing")
    assert gm_control == math.inf  # python-control 0.10.2: phase crossovers exclude z = -1
    assert nyquist_frequency_gain_margin(L) == pytest.approx(2.0 / Ta, rel=1e-14)
    # the same loop as the cone with no servo delay
    m = margins("rcm", "perfect", servo_delay=0.0, k_d=_kd_for_Ta(Ta, 0))
    assert m.control["gm"] == math.inf
    assert m.gain_margin == pytest.approx(2.0 / Ta, rel=1e-12)
    assert m.phase_crossover_frequency == pytest.approx(math.pi / T, rel=1e-12)
    assert abs(m.checks["gain_margin_rho_minus_1"]) < 1e-12


@pytest.mark.parametrize("d,Ta", [(0, 0.5), (1, 0.3), (1, 1.0 / 300.0), (2, 0.2)])
def test_scalar_loop_margins_closed_form(d, Ta):
    m = margins("rcm", "perfect", servo_delay=d * T, k_d=_kd_for_Ta(Ta, d))
    assert m.stable
    assert m.gain_margin == pytest.approx(2 * math.sin(math.pi / (2 * (2 * d + 1))) / Ta,
                                          rel=1e-11)
    assert m.lower_gain_margin is None
    wc = 2 * math.asin(Ta / 2)
    pm = 90.0 - math.degrees((d + 0.5) * wc)
    assert m.crossover_frequency == pytest.approx(wc / T, rel=1e-10)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-8)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / (wc / T), rel=1e-9)
    # extra whole samples k: stable iff T a < 2 sin(pi / (2 (2 (d + k) + 1)))
    k = 0
    while Ta < 2 * math.sin(math.pi / (2 * (2 * (d + k + 1) + 1))):
        k += 1
    assert m.delay_margin_samples == k
    # python-control agrees on the phase margin of this low-order loop
    assert m.control["pm"] == pytest.approx(pm, abs=1e-6)
    assert m.checks["phase_margin_eig_distance"] < 1e-9
    assert m.checks["disk_margin_eig_distance"] < 1e-9
    if d == 0:
        assert m.disk_margin == pytest.approx(2 * (2 - Ta) / (2 + Ta), rel=1e-10)
    # python-control's disk margin on the same grid (no refinement between
    # grid points, so it can only be larger)
    assert m.control["dm"] == pytest.approx(m.disk_margin, rel=1e-5)
    assert m.disk_margin <= m.control["dm"] * (1 + 1e-12)


@functools.lru_cache(maxsize=None)
def _paper(task, user):
    return margins(task, user)


@pytest.fixture(scope="module")
def paper_margins():
    """``margins(task, user)`` at the paper's design with python-control's
    cross-check, computed once per worker (0.2 s of CPU each; seven tests
    read the two operator designs' results, a frozen Margins, and do not
    change them).  A module fixture: conftest gives its tests one xdist
    group, so one worker computes them."""
    return _paper


# (the cone's autonomous design, d = 1 and T a = 1/300, is a closed-form case
# above up to its rotation factor kappa(1) = 1 - 1.3e-5)
@pytest.mark.parametrize("task,user", [("rcm", "human"), ("path", "human")])
def test_paper_designs_eigenvalue_checks(task, user, paper_margins):
    m = paper_margins(task, user)
    d = paper_design(task, user)
    assert m.stable and m.k_d == d["k_d"]
    # upper gain margin: the closed loop at gm * g has spectral radius 1
    assert abs(m.checks["gain_margin_rho_minus_1"]) < 1e-9
    g = m.k_d / (1 - m.k_d)
    g_hi = m.kd_max / (1 - m.kd_max)
    assert m.gain_margin == pytest.approx(g_hi / g, rel=1e-12)
    assert m.checks["fixture_loop_vs_rank_one"] < 1e-9
    assert m.checks["disk_margin_eig_distance"] < 1e-9
    # python-control's gain margin (its FRD fallback is approximate)
    assert m.control["gm_upper_min"] == pytest.approx(m.gain_margin, rel=1e-3)
    assert 0 < m.disk_margin <= 2.0
    assert m.control["dm"] == pytest.approx(m.disk_margin, rel=1e-5)
    assert m.disk_margin <= m.control["dm"] * (1 + 1e-12)
    if m.phase_margin_deg != math.inf:
        assert m.checks["phase_margin_eig_distance"] < 1e-9
        assert m.checks["delay_samples_rho_at_k"] < 1.0 <= m.checks["delay_samples_rho_at_k_plus_1"]
        assert (m.delay_margin_samples + 1) * m.dt >= m.delay_margin_s


def test_cone_human_has_no_gain_crossover(paper_margins):
    # with the human loop closed inside, L(1) = a / h = 0.2 < 1 and |L| < 1
    # everywhere: no phase margin (inf), as python-control also reports
    m = paper_margins("rcm", "human")
    assert m.phase_margin_deg == math.inf and m.delay_margin_s == math.inf
    assert m.control["pm"] == math.inf
    L = symbolic.fixture_loop("rcm", "human", **paper_design("rcm", "human"))
    w = np.linspace(1e-4, math.pi, 3000) / m.dt
    mag = np.abs(np.squeeze(L.frequency_response(w).complex))
    assert mag.max() < 1.0


def test_path_human_delay_samples_against_sensor_latency(paper_margins):
    # k extra loop samples = k extra frames of sensor latency (the fixture's
    # measurement only): independent check with closed_loop's eigenvalues
    m = paper_margins("path", "human")
    d = paper_design("path", "human")
    k = m.delay_margin_samples
    for extra, expect in ((k, True), (k + 1, False)):
        d2 = dict(d, sensor_latency=d["sensor_latency"] + extra * d["sensor_period"])
        r = np.max(np.abs(symbolic.closed_loop("path", "human", **d2).poles()))
        assert (r < 1.0) == expect
    for extra in range(k):
        d2 = dict(d, sensor_latency=d["sensor_latency"] + extra * d["sensor_period"])
        assert np.max(np.abs(symbolic.closed_loop("path", "human", **d2).poles())) < 1.0


def test_phase_margin_spurious_crossover_control_0_10_2_high_order(paper_margins):
    # python-control's 'poly' method on the 47-state path/human loop reports a
    # gain crossover where |L| is far from 1; ours is a true crossover, found
    # again here by a dense grid on python-control's own frequency response
    m = paper_margins("path", "human")
    L = symbolic.fixture_loop("path", "human", **paper_design("path", "human"))
    w = np.linspace(1e-3, math.pi, 5000) / m.dt
    mag = np.abs(np.squeeze(L.frequency_response(w).complex))
    cross = w[np.nonzero(np.diff(np.sign(mag - 1.0)))[0]]
    assert cross.size == 1
    assert m.crossover_frequency == pytest.approx(cross[0], abs=(w[1] - w[0]))
    at_ours = abs(complex(np.squeeze(L(np.exp(1j * m.crossover_frequency * m.dt)))))
    assert at_ours == pytest.approx(1.0, abs=1e-9)
    wgc = m.control["wgc"]
    at_theirs = abs(complex(np.squeeze(L(np.exp(1j * wgc * m.dt)))))
    if abs(at_theirs - 1.0) < 1e-6:
        pytest.skip("python-control's crossover is accurate in this version")
    assert abs(at_theirs - 1.0) > 0.5


def test_lower_gain_margin():
    # a stable piece that starts above k_d = 0 (strong human gain, cone)
    kw = dict(human_gain=7.7, c_tau=0.3, k_d=0.9)
    m = margins("rcm", "human", python_control=False, **kw)
    assert m.stable and m.kd_min > 0.5
    g, g_lo = 0.9 / 0.1, m.kd_min / (1 - m.kd_min)
    assert m.lower_gain_margin == pytest.approx(g_lo / g, rel=1e-12)
    assert abs(m.checks["lower_gain_margin_rho_minus_1"]) < 1e-9
    d = paper_design("rcm", "human")
    d.update(kw)
    d.pop("k_d")
    r = _spectral_radius(symbolic.plant_arrays(
        "rcm", "human", k_d=np.array([m.kd_min - 1e-7, m.kd_min + 1e-7]), **d).A)
    assert r[0] > 1.0 > r[1]


def test_unstable_design_has_no_margins():
    # the autonomous gain 0.5 on the path (the paper used it on the cone only)
    m = margins("path", "perfect", k_d=0.5)
    assert not m.stable and m.spectral_radius > 1
    assert m.gain_margin is None and m.phase_margin_deg is None and m.kd_max is None
    d = m.to_dict()
    assert d["gain_margin"] is None and d["stable"] is False


def test_zero_gain_and_bad_input():
    m = margins("path", "human", k_d=0.0)
    assert m.stable and m.gain_margin == math.inf
    # c_tau = 1 removes the fixture loop (L = 0): nothing to lose
    m = margins("path", "human", c_tau=1.0)
    assert m.stable and m.gain_margin == math.inf and m.disk_margin == 2.0
    assert m.kd_max == 1.0
    with pytest.raises(TypeError, match="kd"):
        margins("path", "human", kd=0.1)
    with pytest.raises(ValueError, match="k_d=1"):
        margins("path", "human", k_d=1.0)
    with pytest.raises(ValueError, match="discrete"):
        nyquist_frequency_gain_margin(control.tf([1.0], [1.0, 1.0]))


@pytest.fixture(scope="module")
def cone_half_margins():
    """``margins("rcm", "perfect", k_d=np.float64(0.5), python_control=False)``
    (the paper's cone design; 0.7 s of CPU: its delay walk's eigenvalues of
    order ~470), computed once per worker for the two tests that read it
    (a numpy scalar k_d, and the delay walk's method), a frozen Margins they
    do not change.  A module fixture: conftest gives its tests one xdist
    group."""
    return margins("rcm", "perfect", k_d=np.float64(0.5), python_control=False)


@pytest.mark.slow
def test_delay_margin_of_a_long_delay_loop_returns_without_huge_eigvals(cone_half_margins):
    # Regression: the cone at k_d = 0.08 tolerates ~5400 extra servo ticks;
    # the whole-sample search used to build and eig dense matrices of that
    # order one after another (it did not return in 10 minutes).  Above the
    # order cap the count is the frequency-domain one, k dt < DM <= (k+1) dt,
    # and the checks say which method gave it.
    m = margins("rcm", "perfect", k_d=0.08, python_control=False)
    assert m.stable
    assert m.delay_margin_samples * m.dt < m.delay_margin_s
    assert (m.delay_margin_samples + 1) * m.dt >= m.delay_margin_s
    assert m.checks["delay_samples_method"].startswith("frequency domain")
    # the paper's cone design (k_d = 0.5, as a numpy scalar: the numbers
    # test's) stays under the cap and is confirmed by eigvals
    m5 = cone_half_margins
    assert m5.checks["delay_samples_method"] == "eigenvalues"


# --------------------------------------------------------------------------
# python-control's figures are flagged, never passed through as vfstab's
# --------------------------------------------------------------------------
def test_control_figures_flagged_path_human_spurious_crossover(paper_margins):
    # python-control 0.10.2 reports PM -18.5 deg at 46.5 rad/s on path/human;
    # the only gain crossover is at 11.24 rad/s (dense grid on python-control's
    # own frequency response: test_phase_margin_spurious_crossover_...)
    m = paper_margins("path", "human")
    agree = m.control_agreement
    assert agree["gm"]["agrees"] and agree["dm"]["agrees"]
    if agree["pm"]["agrees"]:
        pytest.skip(f"python-control {control.__version__} gets this PM right")
    assert not agree["pm"]["agrees"] and not agree["wgc"]["agrees"]
    d = m.to_dict(control=True)
    assert set(d["control_disagrees"]) >= {"pm", "wgc"}
    assert d["control"]["pm"]["vfstab"] == pytest.approx(m.phase_margin_deg)
    # the default JSON carries no python-control figure at all
    assert "control" not in m.to_dict() and "control_disagrees" not in m.to_dict()


def test_control_gain_margin_flagged_path_without_latency():
    # python-control reports gm ~ 1e-15 on the path without latency; the exact
    # stable set gives the upper factor, checked by the spectral radius 1 there
    m = margins("path", "perfect", sensor_latency=0.0, k_d=0.05)
    assert m.verified and abs(m.checks["gain_margin_rho_minus_1"]) < 1e-9
    if m.control_agreement["gm"]["agrees"]:
        pytest.skip(f"python-control {control.__version__} gets this GM right")
    assert m.control["gm"] < 1e-6 < 1.0 < m.gain_margin
    assert "gm" in m.to_dict(control=True)["control_disagrees"]


def test_control_cross_check_optional(paper_margins):
    off = margins("path", "human", python_control=False)
    assert off.control == {"skipped": "python_control=False"}
    assert off.control_agreement == {}
    on = paper_margins("path", "human")
    for key in ("gain_margin", "phase_margin_deg", "disk_margin", "delay_margin_s"):
        assert getattr(off, key) == getattr(on, key)
    with pytest.raises(ValueError, match="python_control='yes'"):
        margins("path", "human", python_control="yes")


# --------------------------------------------------------------------------
# the disk-margin grid in O(K n) memory: Schur back substitution
# --------------------------------------------------------------------------
def test_q_on_grid_against_dense_solves_and_python_control():
    # independent references: batched dense solves of (zI - A0) x = u
    # (analysis._common._q_on_circle) and python-control's frequency response
    # of the fixture loop (L = -g Q)
    from analysis._common import _q_on_circle
    from analysis.margins import _q_on_grid, _rank_one
    from analysis.stability import _design

    design = _design("path", "human", {}, func="test")
    k_d = design.pop("k_d")
    A0, u, v, dt = _rank_one("path", "human", design)
    w = np.linspace(1e-3, math.pi, 257)
    K = w.size
    dense, _ = _q_on_circle(np.broadcast_to(A0, (K,) + A0.shape),
                            np.broadcast_to(u, (K,) + u.shape),
                            np.broadcast_to(v, (K,) + v.shape), w)
    fast = _q_on_grid(A0, u, v)(w)
    assert np.max(np.abs(fast - dense) / np.abs(dense)) < 1e-10
    g = k_d / (1 - k_d)
    L = symbolic.fixture_loop("path", "human", **paper_design("path", "human"))
    ref = np.squeeze(L.frequency_response(w[::32] / dt).complex)
    assert np.max(np.abs(-g * fast[::32] - ref) / np.abs(ref)) < 1e-9


def test_disk_margin_memory_is_linear_in_states():
    # Regression (issue 11): the disk grid held 4096 x n^2 complex numbers
    # (5.9 GB at n = 302).  A 1 ms servo with a 0.15 s human delay (n = 152)
    # now peaks far below the 4096 n^2 * 16 bytes = 1.5 GB of that layout.
    import tracemalloc

    kw = dict(servo_period=0.001, servo_delay=0.001, sensor_period=0.03,
              sensor_latency=0.03, human_delay=0.15)
    tracemalloc.start()
    try:
        m = margins("path", "human", python_control=False, **kw)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    n = 1 + 1 + 150
    assert m.verified and m.checks["disk_margin_eig_distance"] < 1e-8
    assert peak < 0.1 * 4096 * n * n * 16, peak


# --------------------------------------------------------------------------
# bad input names the argument, its value and the allowed range
# --------------------------------------------------------------------------
@pytest.mark.parametrize("value, what", [
    ("0.08", "str"), (np.array([0.05, 0.08]), "shape"), (None, "NoneType"),
    (True, "bool"), (0.05 + 0j, "complex"),
])
def test_margins_rejects_non_numbers(value, what):
    with pytest.raises(TypeError) as info:
        margins("path", "human", k_d=value)
    msg = str(info.value)
    assert msg.startswith("k_d=") and "[0, 1)" in msg and what in msg


@pytest.mark.slow
def test_margins_numbers_accepted_and_other_keywords_checked(cone_half_margins):
    with pytest.raises(TypeError, match="force='2'"):
        margins("path", "human", force="2")
    # numpy scalars and 0-d arrays are numbers
    a = cone_half_margins  # margins("rcm", "perfect", k_d=np.float64(0.5), ...)
    b = margins("rcm", "perfect", k_d=np.array(0.5), python_control=False)
    assert a.verified and b.verified and a.gain_margin == b.gain_margin


def test_nyquist_frequency_gain_margin_is_named_for_what_it_does():
    """0.5/(z^2 - z): its gain margin is 2 (z^2 - z + 0.5 k has |z| = 1 at
    k = 2, Jury), at z = e^{j pi/3}, not at z = -1; the z = -1 check says inf,
    loop_margins says 2, and the old name warns that it checks z = -1 only."""
    from analysis.loops import loop_margins

    L = control.tf([0.5], [1.0, -1.0, 0.0], 1.0)
    assert nyquist_frequency_gain_margin(L) == math.inf
    assert loop_margins(L).gain_margin == pytest.approx(2.0, rel=1e-12)
    with pytest.warns(DeprecationWarning, match="z = -1 only"):
        assert nyquist_gain_margin(L) == math.inf


def test_a_design_within_the_sets_tolerance_of_its_end_is_not_proved(tmp_path):
    # reference: the exact stable set's end and its tolerance
    # (analysis.stability); 1e-10 inside the end the set proves nothing
    from analysis import stable_kd_intervals
    from analysis.gate import check_design

    from tests._programs import run_program

    s = stable_kd_intervals("path", "human")
    (lo, hi), tol = s.intervals[0], s.tolerance
    assert lo == 0.0 and tol == 1e-9
    near, inside = hi - 1e-10, hi - 1e-3
    m = margins("path", "human", k_d=near, python_control=False)
    assert m.verified and not m.proved and m.checks["within_end_tolerance"] == tol
    assert m.to_dict()["proved"] is False
    m2 = margins("path", "human", k_d=inside, python_control=False)
    assert m2.proved and m2.to_dict()["proved"] is True
    c = check_design(dict(task="path", user="human", k_d=near))
    assert not c.passed and any("not proved" in f for f in c.failures)
    assert check_design(dict(task="path", user="human", k_d=inside)).passed
    r = run_program("margins.py", "--task", "path", "--user", "human", "--k-d", repr(near),
                    "--require-stable")
    assert r.returncode == 1 and r.stdout.startswith("NOT PROVED")
    assert "NOT PROVED" in r.stderr
