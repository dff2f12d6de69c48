"""Validation of the exact linear k_d boundary against the nonlinear simulator.

References: the linear boundaries come from analysis.stability (exact
D-decomposition, itself tested against closed forms in test_stability.py);
the simulated boundaries from models.simulate through the growth criterion.
The two are independent computations; the tests check their agreement
(issue 5 target: <= 2 % relative in k_d), the criterion against closed-form
signals, and a known limit of the 1-D linear model (the cone's rotating error
frame) against its closed form 1/cos(Delta) - 1.
"""

import csv
import json
import math
import os

import numpy as np
import pytest
from _programs import run_program

from analysis import stable_kd_intervals
from analysis.validate import (
    VALIDATION_TARGET,
    ValidationCase,
    classify_growth,
    plot_validation,
    rotation_angle,
    validate_boundaries,
    validation_cases,
    validation_csv_text,
    write_validation_csv,
)
from models.params import paper_design
from models.simulate import simulate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T = 1.0 / 300.0
DEG = 180.0 / math.pi


@pytest.fixture(scope="module")
def coarse():
    # resolution 0.005: the horizon resolves a quarter of the 2 % target
    return validate_boundaries(validation_cases("coarse"), resolution=0.005)


# --------------------------------------------------------------------------
# the agreement (issue 5: <= 2 % on a coarse grid)
# --------------------------------------------------------------------------
@pytest.mark.slow
def test_coarse_grid_agreement_within_two_percent(coarse):
    assert len(coarse.cases) == 10 and not coarse.excluded
    assert {(c.case.task, c.case.user) for c in coarse.cases} == {
        ("path", "perfect"), ("path", "human"), ("rcm", "perfect"), ("rcm", "human")}
    assert coarse.max_rel_disagreement <= VALIDATION_TARGET
    for c in coarse.cases:
        assert c.estimate == "interpolated", c.case.label
        # the simulated bracket really is a bracket around its estimate
        assert c.bracket[0] <= c.simulated_boundary <= c.bracket[1]
        assert c.rate_sim[0] <= 0 < c.rate_sim[1]
    # moderate cone boundaries are in the grid, not only k_d* ~ 0.997
    assert min(c.linear_boundary for c in coarse.cases if c.case.task == "rcm") < 0.75


@pytest.mark.slow
def test_simulated_growth_rates_match_linear_rates(coarse):
    # independent check of the criterion's slope: ln(rho)/dt of the linear
    # model at the bracket ends (same gains).  Only where the cone's error
    # frame turns by <= 0.01 rad: the rate is steep in the loop gain
    # (sigma/dt ~ 60-200 /s per unit of ln g), so even the 4e-4 gain factor
    # of the rotating frame at Delta = 0.029 shifts it by 0.026 /s
    checked = [c for c in coarse.cases if c.rotation_angle <= 0.01]
    assert len(checked) == 8
    for c in checked:
        for rs, rl in zip(c.rate_sim, c.rate_lin):
            assert rs == pytest.approx(rl, rel=0.1, abs=0.01), c.case.label


def test_default_boundaries_are_the_closed_forms(coarse):
    # cone, perfect user, one tick of servo delay: T a < 1, k_d < 300/301
    # (1e-7: the cone's rotating error frame, if modelled, moves it by 4e-8)
    c = next(c for c in coarse.cases if c.case.task == "rcm"
             and c.case.user == "perfect" and c.case.params == ())
    assert c.linear_boundary == pytest.approx(300 / 301, abs=1e-7)
    assert c.simulated_boundary == pytest.approx(300 / 301, rel=1e-4)


# --------------------------------------------------------------------------
# the growth criterion
# --------------------------------------------------------------------------
@pytest.mark.parametrize("rho", [0.999, 1.0005, 1.02])
def test_rate_of_a_damped_cosine_is_log_rho(rho):
    # closed form: with windows of whole periods (6 samples) the windowed
    # RMS of rho^k cos(k pi / 3) is exactly geometric with ratio rho^W
    k = np.arange(1200)
    e = (rho ** k * np.cos(k * np.pi / 3 + 0.3))[:, None]
    g = classify_growth(e, initial_error=1.0, settle=0, window=24, ceiling=1e12)
    assert float(g.rate[0]) == pytest.approx(math.log(rho), rel=1e-9)
    assert bool(g.unstable[0]) == (rho > 1)


def test_criterion_classifies_clear_simulations():
    # a clearly stable (half the linear boundary's g) and a clearly unstable
    # (1.5 times it) k_d, simulated directly, both tasks
    for task, e0, W in (("path", 1e-8, 26), ("rcm", 1e-8, 24)):
        kd_star = stable_kd_intervals(task, "perfect").intervals[0][1]
        g = kd_star / (1 - kd_star) * np.array([0.5, 1.5])
        r = simulate(task, "perfect", canonical=True, k_d=g / (1 + g),
                     initial_error=e0, duration=6.0, progress=False)
        ge = classify_growth(r.errors, initial_error=e0, settle=2 * W, window=W,
                             diverged=r.diverged)
        assert ge.unstable.tolist() == [False, True], task
        assert ge.reason[1] in ("ceiling", "rate")


def test_criterion_guards():
    n = 200
    e = np.ones((n, 4))
    e[:, 1] = np.linspace(1, 1e3, n)     # leaves the linear range upwards
    e[:, 2] = np.geomspace(1, 1e-6, n)   # decays by six decades
    g = classify_growth(e, initial_error=1.0, settle=0, window=10,
                        diverged=[False, False, False, True])
    assert g.unstable.tolist() == [False, True, False, True]
    assert g.reason.tolist() == ["rate", "ceiling", "floor", "diverged"]
    assert g.in_range.tolist() == [True, False, False, False]
    assert np.isnan(g.rate[1:]).all() and g.rate[0] == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("kw, name", [
    (dict(settle=-1), "settle"), (dict(window=0), "window"),
    (dict(window=150), "window"), (dict(floor=1.5), "floor"),
    (dict(ceiling=0.5), "ceiling"), (dict(initial_error=0.0), "initial_error"),
])
def test_criterion_bad_arguments(kw, name):
    args = dict(initial_error=1.0, settle=0, window=10)
    args.update(kw)
    with pytest.raises(ValueError, match=name):
        classify_growth(np.ones((200, 2)), **args)


# --------------------------------------------------------------------------
# a known limit of the linear model: the validation detects it
# --------------------------------------------------------------------------
@pytest.mark.slow
def test_rotating_error_frame_of_the_cone():
    # Two cone designs with the same c F s (the same loop gain per unit g)
    # and speeds c F of 10 and 1 rad/s, 3 ticks of servo delay.  A 1-D
    # model gives them the same boundary g*; in the simulator the correction
    # is applied after the error frame turned by Delta = c F T (d + 1/2)
    # (0.1167 and 0.01167 rad), so the loop gain is a cos(Delta) and
    # g*_fast / g*_slow = cos(Delta_slow) / cos(Delta_fast) (closed form,
    # 1 + 6.78e-3; the exact per-tick factor differs by ~1e-4 of that)
    from analysis.validate import linear_model_rotates

    fast = ValidationCase.make("rcm", "perfect", error_scale=DEG, servo_delay=3 * T,
                               force=2.0)
    slow = ValidationCase.make("rcm", "perfect", error_scale=10 * DEG, servo_delay=3 * T,
                               force=0.2)
    d_fast, d_slow = (rotation_angle("rcm", c.design()) for c in (fast, slow))
    assert d_fast == pytest.approx(5.0 * 2.0 * T * 3.5, rel=1e-12)
    res = validate_boundaries([fast, slow], resolution=0.005)
    cf, cs = res.cases
    g = [c.simulated_boundary / (1 - c.simulated_boundary) for c in (cf, cs)]
    expected = math.cos(d_slow) / math.cos(d_fast) - 1
    assert g[0] / g[1] - 1 == pytest.approx(expected, rel=0.05)
    if linear_model_rotates():
        # symbolic.plants models the rotating frame: the validation agrees
        assert res.linear_model_rotates
        assert max(cf.rel_disagreement_g, cs.rel_disagreement_g) < 5e-4
        assert math.isnan(cf.linear_boundary_rotated)
    else:
        # the 1-D model misses it; the cos-scaled diagnosis recovers it
        assert cf.rel_disagreement_g == pytest.approx(1 / math.cos(d_fast) - 1, rel=0.05)
        assert cf.rel_disagreement_rotated < 5e-4


def test_rotation_angle_defaults():
    # 1 rad/s x 1.5 ticks; the straight path does not turn
    assert rotation_angle("rcm", paper_design("rcm", "perfect")) == pytest.approx(0.005)
    assert rotation_angle("path", paper_design("path", "human")) == 0.0


# --------------------------------------------------------------------------
# exclusions, input checks, output
# --------------------------------------------------------------------------
def test_excluded_cases_have_reasons():
    cases = [ValidationCase.make("path", "human", c_tau=1.0),
             ValidationCase.make("rcm", "human", human_gain=3.4, c_tau=0.6)]
    res = validate_boundaries(cases)
    assert res.cases == () and res.n_simulate_calls == 0
    reasons = [x.reason for x in res.excluded]
    assert "no boundary below 1" in reasons[0]
    assert "no stable piece contains k_d = 0+" in reasons[1]
    assert len(res.excluded[1].intervals) == 2
    assert math.isnan(res.max_rel_disagreement)


def test_case_keywords():
    with pytest.raises(TypeError, match="k_d"):
        ValidationCase.make("path", "perfect", k_d=0.1)
    with pytest.raises(TypeError, match="forse"):
        ValidationCase.make("path", "perfect", forse=1.0)
    with pytest.raises(ValueError, match="task"):
        ValidationCase.make("cone", "perfect")
    with pytest.raises(ValueError, match="grid"):
        validation_cases("huge")


@pytest.mark.parametrize("kw, name", [
    (dict(resolution=0.0), "resolution"), (dict(resolution=0.5), "resolution"),
    (dict(kappa=-1.0), "kappa"), (dict(points=3), "points"),
    (dict(points=2.5), "points"), (dict(gamma=1.0), "gamma"),
    (dict(max_samples=10), "max_samples"), (dict(workers=0), "workers"),
    (dict(workers=1.5), "workers"),
])
def test_validate_bad_arguments(kw, name):
    with pytest.raises(ValueError, match=name):
        validate_boundaries((), **kw)


@pytest.mark.slow
def test_csv_round_trip(coarse, tmp_path):
    path = write_validation_csv(coarse, tmp_path / "v.csv")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(coarse.cases)
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".tmp_")]
    for row, c in zip(rows, coarse.cases):
        assert row["status"] == "validated" and row["task"] == c.case.task
        assert float(row["kd_linear"]) == c.linear_boundary
        assert float(row["kd_simulated"]) == c.simulated_boundary
        assert float(row["force"]) == c.case.design()["force"]
    assert validation_csv_text(coarse) == open(path).read()


def test_shipped_tables_read_back(tmp_path):
    # read_validation_csv gives back the same text, and the summary of the
    # full run's table equals what that run reported from its own objects
    # (its --json summary, recorded when paper_figs/validation_full.csv was
    # made: 79 unresolved, 141 Floquet references at the stable end, 81
    # resolved by them, 111 within 1 %, largest resolved disagreement 0.1036)
    from analysis.validate import read_validation_csv

    for name, model in (("validation.csv", "canonical"), ("validation_full.csv", "full")):
        path = os.path.join(ROOT, "paper_figs", name)
        res = read_validation_csv(path, model=model)
        with open(path, encoding="utf-8") as fh:
            assert validation_csv_text(res) == fh.read(), name
    s = res.summary()
    assert (s["n_cases"], s["n_excluded"], s["n_unresolved"]) == (220, 3, 79)
    assert (s["n_floquet"], s["n_resolved_by_floquet"], s["n_floquet_within_1pct"]) == (
        141, 81, 111)
    assert s["max_rel_disagreement_resolved"] == 0.10356233379918875
    assert (s["n_simulated_above_linear"], s["n_stable_over_bracket"]) == (77, 2)
    assert s["max_nonconservative"] == 0.01357284060345546
    with pytest.raises(ValueError, match="model="):
        read_validation_csv(path, model="other")
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a validation table"):
        read_validation_csv(str(tmp_path / "x.csv"), model="full")
    bad = run_program("validate.py", "--replot", str(tmp_path / "x.csv"),
                      "--out", str(tmp_path / "o"))
    assert bad.returncode == 2 and "--replot" in bad.stderr
    assert not os.path.exists(tmp_path / "o")
    ok = run_program("validate.py", "--model", "full", "--replot", path, "--json",
                     "--out", str(tmp_path / "o"))
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["n_unresolved"] == 79
    assert os.path.getsize(tmp_path / "o" / "validation_full.png") > 10_000


def test_plot_returns_artists(coarse):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3)
    arts = plot_validation(coarse, axes)
    assert len(arts) > 10
    assert axes[0].get_xlim() == (0.0, 1.0)


def test_script_bad_option():
    # in this process (tests/_programs.py); test_script_json runs the program
    bad = run_program("validate.py", "--points", "2")
    assert bad.returncode == 2 and "--points" in bad.stderr
    assert len(bad.stderr.strip().splitlines()[-1]) > 0
    bad = run_program("validate.py", "--workers", "0")
    assert bad.returncode == 2 and "--workers" in bad.stderr


def test_workers_give_the_same_result():
    # the groups (task, user, simulator structure) validated in two worker
    # processes: the same table, byte for byte, and the same summary as in
    # this process (the reference is the one-process run, whose agreement
    # with the linear boundaries the tests above check); four groups, one
    # of them with the retry-free two-case batch, one excluded case
    cases = [ValidationCase.make("path", "perfect"),
             ValidationCase.make("path", "perfect", force=4.0),
             ValidationCase.make("rcm", "perfect"),
             ValidationCase.make("rcm", "human", servo_delay=3 * T),
             ValidationCase.make("path", "human", c_tau=1.0)]
    seen = {1: [], 2: []}
    res = {w: validate_boundaries(cases, resolution=0.02, points=4, workers=w,
                                  progress=seen[w].append) for w in (1, 2)}
    assert validation_csv_text(res[2]) == validation_csv_text(res[1])
    s1, s2 = res[1].summary(), res[2].summary()
    s1.pop("elapsed_s"), s2.pop("elapsed_s")
    assert json.dumps(s1, sort_keys=True) == json.dumps(s2, sort_keys=True)
    assert len(res[1].cases) == 4 and len(res[1].excluded) == 1
    # every simulate call reported, in the order the groups were collected
    assert sorted(seen[2]) == sorted(seen[1]) and len(seen[1]) == res[1].n_simulate_calls


@pytest.mark.slow  # the ten coarse-grid cases
def test_script_json(tmp_path):
    # validate.py's main() in this process (tests/_programs.py; its workers
    # are forks of this one): its new-interpreter test is
    # tests/test_cli_faults.py's Ctrl-C run
    ok = run_program("validate.py", "--grid", "coarse", "--resolution", "0.05",
                     "--points", "4", "--no-plot", "--json", "--out", str(tmp_path))
    assert ok.returncode == 0, ok.stderr
    out = json.loads(ok.stdout)
    assert out["n_cases"] == 10 and out["max_rel_disagreement"] <= VALIDATION_TARGET
    assert os.path.exists(tmp_path / "validation.csv")


# --------------------------------------------------------------------------
# the paper's observations: factor attribution, margins of the choices
# --------------------------------------------------------------------------
def test_kd_gap_factors_are_the_closed_form_ratios():
    from analysis.validate import explain_kd_gap, loop_delay

    x = explain_kd_gap(("path", "perfect"), ("rcm", "perfect"))
    one = {s.name: s for s in x.one_at_a_time}
    # perfect user: g* = a*(timing) / (c (1 - c_tau) F s) exactly, so each
    # gain factor scales g* inversely (closed form ratios of the defaults)
    assert one["error_scale"].log_ratio == pytest.approx(math.log(22360.679775), rel=1e-8)
    assert one["c"].log_ratio == pytest.approx(math.log(0.004 / 5.0), rel=1e-8)
    assert one["force"].log_ratio == pytest.approx(math.log(10.0), rel=1e-8)
    assert one["c_tau"].log_ratio == pytest.approx(math.log(0.7), rel=1e-7)
    grouped = {s.name: s for s in x.grouped}
    # the cone's timing (N = 1, one tick of delay): T a* = 1, a* = 300 /s
    assert grouped["timing"].a_star == pytest.approx(300.0, rel=1e-8)
    # exactly additive on the path's plant; the cone's rotating frame (if
    # modelled) adds 1.3e-5 to the total
    assert sum(s.log_ratio for s in x.grouped) == pytest.approx(x.chain[-1].log_ratio, abs=1e-7)
    assert x.chain[-1].log_ratio == pytest.approx(x.total_log_ratio, abs=1e-4)
    # the chain runs on the path's plant; the cone's own (rotating frame,
    # if modelled: 4e-8 at the defaults) may differ by that much
    assert x.chain_residual <= 1e-7
    assert x.target_step.kd_star == pytest.approx(300 / 301, abs=1e-7)
    assert x.tau == (pytest.approx(16 / 300), pytest.approx(1.5 / 300))
    assert loop_delay(paper_design("path", "perfect")) == pytest.approx(16 / 300)


def test_kd_gap_with_the_operator_keeps_his_loop():
    from analysis.validate import explain_kd_gap

    x = explain_kd_gap(("path", "human"), ("rcm", "perfect"))
    c = next(s for s in x.one_at_a_time if s.name == "c")
    # h = c c_tau K_h kept: K_h rescaled by 0.004 / 5
    assert c.replaced["human_gain"] == pytest.approx(300.0 * 0.004 / 5.0)
    assert x.chain[0].name == "user"
    assert x.chain[-1].kd_star == pytest.approx(x.target_step.kd_star, abs=1e-7)
    with pytest.raises(ValueError, match="target"):
        explain_kd_gap(("path", "perfect"), ("rcm", "human"))


def test_design_figures_closed_forms():
    from analysis.validate import design_figures

    # cone, k_d = 0.5: z^2 - z + T a = 0 with T a = 1/300; dominant root
    # (tolerances allow the rotating-frame factor 1 - 1.3e-5 of the cone)
    f = design_figures("rcm", "perfect", 0.5)
    z = (1 + math.sqrt(1 - 4 / 300)) / 2
    assert f.spectral_radius == pytest.approx(z, rel=1e-6)
    assert f.time_constant_s == pytest.approx(-T / math.log(z), rel=1e-4)
    assert f.margins.gain_margin == pytest.approx(300.0, rel=1e-4)
    assert f.kd_max == pytest.approx(300 / 301, abs=1e-7)
    # 0.5 on the path: unstable, no margins, a growth time instead
    u = design_figures("path", "human", 0.5, with_margins=False)
    assert u.spectral_radius > 1 and u.margins is None and u.time_constant_s < 0
    assert u.a == pytest.approx(0.004 * 0.7 * 2.0 * 22360.679775, rel=1e-9)


def test_explain_script_bad_options():
    # explain_paper.py's main() in this process (tests/_programs.py; the
    # program runs in a new interpreter in test_cli_faults.py)
    for args, opt in ((["--locus-points", "3"], "--locus-points"),
                      (["--duration", "-1"], "--duration")):
        r = run_program("explain_paper.py", *args)
        assert r.returncode == 2 and opt in r.stderr
