"""Tests of the limit-cycle reading of a simulation (analysis/runcheck.py,
models/simulate/oscillation.py).

References, independent of the detector:

* the describing function of the law's normal velocity on a straight path,
  perfect user: ``v_n = c (1 - c_tau) F g u / (1 + g^2 u^2)`` (eqs. 8, 11
  with ``u`` perpendicular to ``D``), whose sinusoidal-input gain is
  ``N(x) = 2 (1 - 1/sqrt(1 + x^2)) / x^2``, ``x = g A`` (``A`` in pixels;
  ``int_0^{2 pi} sin^2 / (1 + x^2 sin^2) = 2 pi (1 - 1/sqrt(1 + x^2)) / x^2``).
  A limit cycle balances ``N g = g*`` (``g*`` the linear boundary) at the
  boundary's crossing frequency;
* that crossing frequency and ``g*`` from the D-decomposition
  (:func:`analysis.stable_kd_intervals`, confirmed by eigenvalues there);
* the frame polynomial ``z^3 - z^2 + 9 T a z + T a`` of the autonomous path
  (tests/test_gate.py) for the linear spectral radius;
* synthetic signals with known amplitude, frequency and envelope.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from analysis import check_run, stable_kd_intervals
from models.params import PIXELS_PER_METRE, SERVO_PERIOD
from models.simulate import detect_oscillation, simulate


def _df_amplitude(k_d, g_star):
    """Limit-cycle amplitude (m) from the describing function."""
    g = k_d / (1 - k_d)

    def N(x):
        return 2 * (1 - 1 / math.sqrt(1 + x * x)) / (x * x)

    x = brentq(lambda x: N(x) - g_star / g, 1e-3, 1e3)
    return x / g / PIXELS_PER_METRE


def _frame_radius(k_d, F=2.0):
    g = k_d / (1 - k_d)
    Ta = SERVO_PERIOD * 0.004 * 0.7 * F * PIXELS_PER_METRE * g
    return float(max(abs(np.roots([1, -1, 9 * Ta, Ta]))))


@pytest.fixture(scope="module")
def boundary():
    s = stable_kd_intervals("path", "perfect")
    (lo, hi), = s.intervals
    crossing, = [c for c in s.crossings if c.boundary]
    return hi / (1 - hi), crossing.frequency / (2 * math.pi)


@pytest.mark.parametrize("k_d, amp_rtol, f_rtol", [
    # measured: amplitude 0.2 % / 1.7 % from the describing function,
    # frequency 0.01 % / 0.45 % from the boundary crossing (4.7222 Hz)
    (0.2, 0.02, 0.005),
    (0.3, 0.04, 0.01),
])
def test_unstable_path_is_a_limit_cycle_at_the_describing_function(
        boundary, k_d, amp_rtol, f_rtol):
    g_star, f_cross = boundary
    r = simulate("path", "perfect", k_d=k_d, path="line", initial_error=2e-5,
                 duration=20.0)
    c = check_run(r)
    assert not r.diverged
    assert c.verdict == "limit_cycle" and not c.linear_stable and c.linear_proved
    assert c.linear_spectral_radius == pytest.approx(_frame_radius(k_d), rel=1e-9)
    lc = c.limit_cycle
    assert lc["amplitude"] == pytest.approx(_df_amplitude(k_d, g_star), rel=amp_rtol)
    assert lc["frequency_hz"] == pytest.approx(f_cross, rel=f_rtol)
    assert 0.9 < lc["envelope_ratio"] < 1.1 and lc["cycles"] > 40
    d = c.as_dict()
    assert d["limit_cycle"]["amplitude"] == lc["amplitude"] and d["linear_stable"] is False


def test_issue_case_sine_path_kd_03_reports_the_limit_cycle():
    """Regression (issue 10): k_d 0.3 on the sine path reported only
    'diverged false'."""
    r = simulate("path", "perfect", k_d=0.3)
    c = check_run(r)
    assert not r.diverged and c.verdict == "limit_cycle"
    assert c.linear_spectral_radius == pytest.approx(_frame_radius(0.3), rel=1e-9)
    assert c.linear_spectral_radius > 1.3
    assert "UNSTABLE" in c.note and "limit cycle" in c.note


@pytest.mark.parametrize("kw", [
    dict(path="line", initial_error=2e-5, duration=20.0),
    dict(),  # the sine path to its end point: the curvature-forced error only
])
def test_stable_default_design_settles(kw):
    r = simulate("path", "perfect", **kw)      # k_d = 0.055, the default
    c = check_run(r)
    assert c.verdict == "settled" and c.limit_cycle is None
    assert c.linear_spectral_radius == pytest.approx(_frame_radius(0.055), rel=1e-9)
    assert not c.oscillation.sustained


def test_tremor_of_a_stable_design_is_not_a_limit_cycle():
    r = simulate("path", "human", path="line", initial_error=2e-5, duration=20.0)
    c = check_run(r)
    assert c.linear_stable and c.verdict == "sustained_oscillation"
    lo, hi = r.options["human"].tremor_band     # the operator's tremor, Hz
    assert lo <= c.oscillation.frequency_hz <= hi
    assert c.limit_cycle is None


def test_divergence_is_reported_first():
    r = simulate("path", "perfect", k_d=0.3, path="line", initial_error=2e-5,
                 duration=5.0, divergence_bound=5e-5)
    c = check_run(r)
    assert r.diverged and c.verdict == "diverged" and c.limit_cycle is None


def test_batch_needs_a_member():
    r = simulate("path", "perfect", k_d=[0.055, 0.3], path="line",
                 initial_error=2e-5, duration=10.0)
    with pytest.raises(ValueError, match="index"):
        check_run(r)
    assert [check_run(r, i).verdict for i in range(2)] == ["settled", "limit_cycle"]


# ----------------------------------------------------------- the detector
T30 = np.arange(0.0, 20.0, 1 / 30)


@pytest.mark.parametrize("a, f", [(0.1, 5.0), (3e-6, 4.72), (1.0, 11.3)])
def test_detector_recovers_a_sinusoid_on_a_slow_drift(a, f):
    e = a * np.sin(2 * np.pi * f * T30 + 0.3) + a * (0.05 * T30 - 0.002 * T30 ** 2)
    o = detect_oscillation(T30, e)
    assert o.sustained
    assert o.amplitude == pytest.approx(a, rel=1e-6)
    assert o.frequency_hz == pytest.approx(f, rel=1e-6)
    assert o.share > 0.999 and o.window_s[0] == pytest.approx(10.0, abs=1 / 30)


@pytest.mark.parametrize("rate, reason", [(-0.5, "decaying"), (0.3, "still growing")])
def test_detector_rejects_decay_and_growth(rate, reason):
    e = np.exp(rate * T30) * np.sin(2 * np.pi * 5 * T30)
    o = detect_oscillation(T30, e)
    assert not o.sustained and o.reason.startswith(reason)
    # the envelope ratio over the window's two halves (5 s apart): e^(5 rate)
    assert o.envelope_ratio == pytest.approx(math.exp(5 * rate), rel=0.05)


def test_detector_rejects_noise_and_slow_forcing():
    rng = np.random.default_rng(3)
    assert not detect_oscillation(T30, rng.standard_normal(T30.size)).sustained
    # a bump per 10 s (the sine path's crests) is the slow part, not a cycle
    bump = 1 / (1 + ((T30 % 10 - 5) / 0.4) ** 2)
    assert not detect_oscillation(T30, bump).sustained
    o = detect_oscillation(T30[:40], np.sin(2 * np.pi * 5 * T30[:40]))
    assert not o.sustained and "too short" in o.reason


def test_detector_stops_at_the_stop_time():
    e = np.where(T30 < 12, np.sin(2 * np.pi * 5 * T30), 0.0)
    o = detect_oscillation(T30, e, stop_time=12.0)
    assert o.sustained and o.window_s == pytest.approx((6.0, 12.0), abs=1 / 30)


@pytest.mark.parametrize("kw, name", [
    (dict(min_cycles=0), "min_cycles"), (dict(min_share=1.5), "min_share"),
    (dict(sustain_rtol=1.0), "sustain_rtol"), (dict(floor=-1.0), "floor"),
])
def test_detector_names_bad_options(kw, name):
    with pytest.raises(ValueError, match=name):
        detect_oscillation(T30, np.sin(T30), **kw)
    with pytest.raises(ValueError, match="shapes"):
        detect_oscillation(T30, T30[:-1])
