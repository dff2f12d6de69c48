"""Floquet (monodromy) analysis of the path loop along periodic curves.

References: the straight path's exact boundary (analysis.stability, D-
decomposition), the frozen-curvature frame map of analysis.curvature (an
independent tick-level construction at one curvature: the circle's loop is
time-invariant in the frame that turns with the tool), the shift symmetry
(exact multiplier 1 on the circle), and the full simulator (slow test).
"""

import math

import numpy as np
import pytest
from _programs import run_program

from analysis.curvature import _Model, _parse, frozen_curvature_boundary
from analysis.floquet import (PeriodicCurve, augmented_monodromy, circle_curve,
                              floquet_exponent, periodic_monodromy,
                              periodic_stable_kd_intervals, sine_curve,
                              sine_floquet_check)
from analysis.stability import stable_kd_intervals
from models.params import paper_design

KAPPA = 281.96   # the sine's crest curvature (1/m)


def _design(user):
    return {k: v for k, v in paper_design("path", user).items() if k != "k_d"}


def _whole_frames_circle(d, frames, kappa=KAPPA):
    V, T, N = d["c"] * d["force"], d["servo_period"], 10
    return circle_curve(1.0 / kappa, period=frames * N * V * T)


def test_straight_curve_is_the_canonical_model():
    # zero curvature: the Floquet boundary is the straight path's exact one
    d = _design("perfect")
    flat = PeriodicCurve(theta=lambda s: np.zeros(np.shape(s)),
                         curvature=lambda s: np.zeros(np.shape(s)), period=0.01)
    r = periodic_stable_kd_intervals(flat, "perfect", points=12, **d)
    ref = stable_kd_intervals("path", "perfect", **d).intervals[0][1]
    assert abs(r.intervals[0][1] - ref) < 1e-9
    assert r.certified is False and "Floquet" in r.note and "quasi-static" in r.note


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_circle_monodromy_is_the_frozen_frame_map_power(user):
    # constant curvature: the period product is the frozen frame map to the
    # power of the number of frames (analysis.curvature's construction)
    d = _design(user)
    frames = 37
    g = 0.25
    Phi, M, ratio = periodic_monodromy(_whole_frames_circle(d, frames), g, user, **d)
    assert M == 10 * frames and abs(ratio - 1.0) < 1e-12
    m = _Model(KAPPA, *_parse(user, d), true_push=user == "human")
    F = np.linalg.matrix_power(m.frame_map(g)[0], frames)
    assert np.max(np.abs(Phi - F)) < 1e-8 * np.max(np.abs(F))


def test_circle_boundary_is_the_frozen_boundary():
    d = _design("perfect")
    r = periodic_stable_kd_intervals(_whole_frames_circle(d, 37), "perfect", points=12, **d)
    b = frozen_curvature_boundary(KAPPA, "perfect", **d)
    assert abs(r.intervals[0][1] - b.kd_star) < 1e-9


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_neutral_mode_is_the_shift_symmetry(user):
    # with the absolute along-track offset as states, the circle's monodromy
    # has a multiplier exactly 1 whose eigenvector is delta e = 0, delta sigma
    # = const (the along-path shift); the other multipliers are the reduced
    # model's (the shift projected out)
    d = _design(user)
    cur = _whole_frames_circle(d, 4)
    g = 0.2
    Pa = augmented_monodromy(cur, g, user, **d)
    Pr = periodic_monodromy(cur, g, user, **d)[0]
    H = Pr.shape[0]
    ev, vec = np.linalg.eig(Pa)
    i = int(np.argmin(np.abs(ev - 1.0)))
    assert abs(ev[i] - 1.0) < 1e-12
    v = np.real(vec[:, i] / vec[H, i])
    assert np.max(np.abs(v[:H])) < 1e-9 and np.max(np.abs(v[H:] - 1.0)) < 1e-9
    # the multiplier 1 is simple
    assert np.sum(np.abs(ev - 1.0) < 1e-6) == 1
    rest = np.sort(np.abs(np.delete(ev, i)))[-6:]
    red = np.sort(np.abs(np.linalg.eigvals(Pr)))[-6:]
    assert np.allclose(rest, red, rtol=1e-8, atol=1e-12)


@pytest.fixture(scope="module")
def sine_perfect_10():
    """The paper design's Floquet pieces on the sine (10 grid points),
    computed once for the two tests that read them."""
    return periodic_stable_kd_intervals(sine_curve(), "perfect", points=10,
                                        **_design("perfect"))


def test_sine_result_and_exponent_signs(sine_perfect_10):
    d = _design("perfect")
    cur = sine_curve()
    r = sine_perfect_10
    kd = r.intervals[0][1]
    assert r.design["ticks_per_period"] % 10 == 0
    assert abs(r.design["speed_ratio"] - 1.0) < 10 / r.design["ticks_per_period"]
    g = kd / (1 - kd)
    assert floquet_exponent(cur, g * 0.98, "perfect", **d) < 0
    assert floquet_exponent(cur, g * 1.02, "perfect", **d) > 0
    # the curve raises the boundary above the straight one (forced offset)
    ref = stable_kd_intervals("path", "perfect", **d).intervals[0][1]
    assert kd > ref


def test_sine_check_agrees_with_the_stable_set(sine_perfect_10):
    d = _design("perfect")
    kd, ex = sine_floquet_check("perfect", (0.1, 0.3), points=8, **d)
    r = sine_perfect_10
    assert abs(kd - r.intervals[0][1]) < 1e-8
    assert ex[0] < 0 < ex[1]


def test_bad_input():
    with pytest.raises(ValueError, match="radius"):
        circle_curve(-1.0)
    with pytest.raises(ValueError, match="points"):
        periodic_stable_kd_intervals(sine_curve(), "perfect", points=3, **_design("perfect"))
    with pytest.raises(ValueError, match="user"):
        periodic_monodromy(sine_curve(), 0.1, "robot", **_design("perfect"))
    with pytest.raises(ValueError, match="g_bounds"):
        periodic_stable_kd_intervals(sine_curve(), "perfect", g_bounds=(1.0, 0.5),
                                     **_design("perfect"))


@pytest.mark.slow
def test_sine_floquet_against_full_simulator():
    # the full simulator's twin runs on the sine path (independent of the
    # linearisation): the Floquet boundary within 1 % on two small-turn cases
    from analysis.validate import ValidationCase, validate_boundaries

    cases = [ValidationCase.make("path", "perfect"),
             ValidationCase.make("path", "perfect", sensor_latency=0.0, c_tau=0.6)]
    res = validate_boundaries(cases, model="full", points=6)
    for c in res.cases:
        assert c.rel_disagreement_floquet < 0.01, (c.case.label, c.floquet_boundary,
                                                   c.simulated_boundary)
    # the paper's design is resolved by the exponents at both bracket ends; at
    # c_tau 0.6 without latency the crossing is through z = -1 and steep (rho
    # 0.67 to 32 within 0.25 % in k_d), and at the twins' upper bracket end the
    # orbit's Newton iteration can stall: that case is then reported
    # unresolved with its note, never resolved on a guess
    assert res.cases[0].resolved, res.cases[0].note
    assert res.cases[1].resolved or "no Floquet exponent" in res.cases[1].note


@pytest.mark.slow
def test_stable_kd_cli_reference_sine():
    # stable_kd.py's main() in this process (tests/_programs.py; its subprocess
    # tests are in test_analysis_cli.py)
    import json

    r = run_program("stable_kd.py", "--task", "path", "--user", "perfect",
                    "--reference", "sine", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["certified"] is False and d["method"] == "floquet grid+brentq"
    assert d["design"]["stable"] is True and d["design"]["floquet_exponent_per_s"] < 0
    bad = run_program("stable_kd.py", "--task", "rcm", "--user", "perfect",
                      "--reference", "sine")
    assert bad.returncode == 2 and "--reference sine" in bad.stderr
