"""The full simulator against the linear model (analysis/full_model.py and
validate_boundaries(model="full")).

References: the exact linear boundary (analysis.stability); the frozen-gain
prediction of the push variation (a quadrature of the push signal, no
simulation); the closed-form roots of the arm's own loop, checked against a
direct iteration of its recursion; and the full simulator itself run
directly (divergence flags).
"""

import functools
import json
import math
import os

import numpy as np
import pytest
from _programs import program, run_program

from analysis.full_model import (
    OPERATOR_VARIANTS,
    arm_admittance_radius,
    extras_csv_text,
    frozen_push_shift,
    operator_extras_effect,
)
from analysis.validate import ValidationCase, validate_boundaries
from models.params import paper_design
from models.simulate import simulate
from models.users import HumanModel

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MK = ValidationCase.make


def _ln_g_shift(c):
    g = lambda k: k / (1.0 - k)  # noqa: E731
    return math.log(g(c.simulated_boundary) / g(c.linear_boundary))


# The operator's extras, one variant at a time: operator_extras_effect
# computes each variant by its own validate_boundaries call, so the rows of a
# subset of variants are those of the default run.  The tests below split the
# variants so that the three long ones (the path's generic tick loop: the
# operator who sees the true error, and the two with the arm) run in
# different tests; the four tests form one xdist group (handed out with the
# slow tests first), so that the variant two of them read is run once.
# floquet=False: the sine path's Floquet references (about half of the CPU
# of the other variants) are not what these tests check; test_floquet.py does.
_EXTRAS_SPLIT = {
    "no push": ("no extras (sees the display)", "tremor only",
                "canonical (sees the true error)"),
    "push": ("documented operator", "push variation only"),
    "arm": ("van Beek arm only (sees the display)", "no extras (sees the display)"),
    "arm + push": ("documented operator + van Beek arm",),
}


# Every variant's path case with a shorter horizon: the plan's 2 settling +
# 8 measured windows of one curvature period (303 samples of 1/30 s: 101 s
# of motion; for the three long variants 2 x 24 members x 30 300 ticks of
# the generic loop at ~140 us a tick, 8.5 s of CPU a variant, for the
# displayed operator the frame loop's 1.4 s) are cut by max_samples to 1 + 3
# (1212 samples, 40.4 s; 3.0 s and 0.5 s).  The plan still meets its own
# criteria there: the transients decay by 1e6 in 12 samples (rho2 0.32), and
# 3 windows measure 909 samples, more than the 436 that resolve the
# requested 0.5 % in g (resolution_g 0.0024).  The shifts this reads,
# against the full horizon's: canonical 4.04e-4 (4.03e-4), arm 4.60e-4
# (4.58e-4), arm + push minus the frozen-push prediction 5.2e-4 (6.1e-4), no
# extras -7.3e-5 (-7.1e-5), tremor only -6.8e-5 (2.4e-5), push only minus
# its prediction -3.8e-5 (5.5e-5), documented minus push only 6.7e-5
# (8.6e-5).  The cone's cases (514 samples, or excluded) are unchanged.
_MAX_SAMPLES = 1212


@functools.lru_cache(maxsize=None)
def _variant_rows(name):
    from analysis.full_model import _variants

    chosen = [(n, h) for n, h in _variants() if n == name]
    assert len(chosen) == 1, name
    return tuple(operator_extras_effect(resolution=0.005, floquet=False, variants=chosen,
                                        max_samples=_MAX_SAMPLES))


def _extras(*names):
    assert len(names) == len(set(names)), names
    return {(r.variant, r.task): r for n in names for r in _variant_rows(n)}


@pytest.fixture(scope="module")
def extras_rows():
    """:func:`_extras`: each variant's rows computed once per worker ("no
    extras (sees the display)" is read by two of the tests below: 0.7 s of
    CPU).  A module fixture: conftest gives its tests one xdist group, so
    that they share the rows."""
    return _extras


@pytest.mark.slow
def test_full_simulator_at_the_paper_designs():
    # the sine path's cases on 4 curvature windows (_MAX_SAMPLES): shifts
    # 1.42e-3 and, minus the prediction, 2.9e-5 (1.42e-3 and 1.4e-4 on the
    # plan's 10); the cone's cases (448 and 514 samples) are the same runs
    res = validate_boundaries([MK("path", "perfect"), MK("path", "human"),
                               MK("rcm", "perfect"), MK("rcm", "human")],
                              resolution=0.005, model="full", floquet=False,
                              max_samples=_MAX_SAMPLES)
    assert res.model == "full" and "twin runs" in res.criterion
    # the Floquet references skipped (floquet=False; test_floquet.py has them)
    assert all(math.isnan(c.floquet_boundary) for c in res.cases)
    by = {(c.case.task, c.case.user): c for c in res.cases}
    assert len(by) == 4
    for key, c in by.items():
        assert c.estimate == "interpolated", key
    # the perfect user on the sine path and on the joint-space cone: the
    # straight-path / exact-rotation linear model holds to 0.5 % in g
    assert abs(_ln_g_shift(by["path", "perfect"])) < 5e-3
    assert abs(_ln_g_shift(by["rcm", "perfect"])) < 5e-3
    # the operator: the shift is the push variation's frozen-gain prediction
    for task in ("path", "rcm"):
        c = by[task, "human"]
        pred = frozen_push_shift(task, HumanModel(), settle_s=c.settle_s,
                                 horizon_s=c.horizon_s)
        assert abs(_ln_g_shift(c) - pred) < 4e-3, (task, _ln_g_shift(c), pred)
    # on the cone it is large enough to matter: the simulator goes unstable
    # below the linear boundary (measured -2.3 % in g)
    assert _ln_g_shift(by["rcm", "human"]) < -0.01
    s = res.summary()
    assert s["model"] == "full" and s["max_nonconservative"] > 0


def test_operator_extras_split_covers_every_variant():
    # the tests below check every variant of the default run
    names = {n for group in _EXTRAS_SPLIT.values() for n in group}
    assert names == set(OPERATOR_VARIANTS) and len(OPERATOR_VARIANTS) == 7


@pytest.mark.slow
@pytest.mark.parametrize("variant", _EXTRAS_SPLIT["no push"])
def test_operator_extras_without_push_variation(variant, extras_rows):
    # without push variation (tremor, display, or neither) the full
    # simulator's boundary is the linear one to 0.1 % in g
    extras = extras_rows(variant)
    assert {v for v, _ in extras} == {variant}
    for task in ("path", "rcm"):
        r = extras[variant, task]
        assert abs(r.shift_g) < 1e-3, (variant, task, r.shift_g)
        assert r.frozen_push_prediction == 0.0


@pytest.mark.slow
def test_operator_extras_push_variation(extras_rows):
    extras = extras_rows(*_EXTRAS_SPLIT["push"])
    for task in ("path", "rcm"):
        # the push variation alone carries the documented operator's shift
        doc, push = extras["documented operator", task], extras["push variation only", task]
        assert abs(doc.shift_g - push.shift_g) < 1e-3
        assert abs(push.shift_g - push.frozen_push_prediction) < 4e-3
    text = extras_csv_text(list(extras.values()))
    assert text.splitlines()[0].startswith("variant,task,label,kd_linear")
    assert len(text.splitlines()) == 1 + len(extras) == 1 + 4


@pytest.mark.slow
def test_operator_extras_van_beek_arm(extras_rows):
    # the van Beek arm, now in the linear model too (symbolic arm_*
    # keywords): on the path the two boundaries agree to 0.2 % in g
    extras = extras_rows(*_EXTRAS_SPLIT["arm"])
    arm = extras["van Beek arm only (sees the display)", "path"]
    assert arm.kd_linear != extras["no extras (sees the display)", "path"].kd_linear
    assert abs(arm.shift_g) < 2e-3
    # on the cone the linear model with the arm has no stable k_d at all
    # (the arm's own loop, below): the case is excluded, with the reason
    cone = extras["van Beek arm only (sees the display)", "rcm"]
    assert math.isnan(cone.kd_linear) and "no stable k_d" in cone.note
    text = extras_csv_text(list(extras.values()))
    assert len(text.splitlines()) == 1 + len(extras) == 1 + 4


@pytest.mark.slow
def test_operator_extras_van_beek_arm_with_push_variation(extras_rows):
    # with the documented operator the push variation adds its frozen-gain
    # shift on top of the arm's boundary on the path; the cone is excluded
    extras = extras_rows(*_EXTRAS_SPLIT["arm + push"])
    both = extras["documented operator + van Beek arm", "path"]
    assert abs(both.shift_g - both.frozen_push_prediction) < 4e-3
    cone = extras["documented operator + van Beek arm", "rcm"]
    assert math.isnan(cone.kd_linear) and "no stable k_d" in cone.note


def test_arm_loop_roots_against_its_recursion_and_the_simulator():
    # reference 1: iterate the recursion of the module docstring directly
    T, d = 1.0 / 300.0, 1
    arm = HumanModel().with_arm()
    M, B, K = arm.arm_mass, arm.arm_damping, arm.arm_stiffness
    for task, c, ct, r2 in (("rcm", 5.0, 0.3, arm.lever_arm ** 2),
                            ("rcm", 5.0, 0.05, arm.lever_arm ** 2),
                            ("path", 0.004, 0.3, 1.0)):
        a = T * c * ct * r2
        rho = arm_admittance_radius(task, arm, c=c, c_tau=ct)
        e = [0.0] * (d + 3) + [1e-6]
        for _ in range(400 if rho > 1.01 else 3000):
            k = len(e) - 1
            e.append(e[k] - a * (M / T**2 * (e[k - d] - 2 * e[k - d - 1] + e[k - d - 2])
                                 + B / T * (e[k - d] - e[k - d - 1]) + K * e[k - d]))
        tail = np.abs(np.array(e[-200:]))
        if rho > 1.01:  # growth per tick from the last 200 ticks' envelope
            rate = math.log(tail[100:].max() / tail[:100].max()) / 100
            assert rate == pytest.approx(math.log(rho), rel=0.05)
        else:
            assert rho < 1.0 + 1e-9 and tail.max() < 1e-3
    # reference 2: the full simulator with the arm at k_d = 0
    cone = simulate("rcm", "human", k_d=0.0, duration=1.0, human=arm, progress=False)
    assert bool(cone.diverged) and arm_admittance_radius("rcm") > 1.5
    path = simulate("path", "human", k_d=0.0, duration=3.0, human=arm, progress=False)
    assert not bool(path.diverged) and arm_admittance_radius("path") < 1.0


def test_path_case_without_an_orbit_reference_takes_the_growth_check(monkeypatch):
    # the orbit model has the display operator only: for the canonical
    # operator (sees the true error) the path case has no Floquet reference.
    # It was then labelled resolved with no check at all; it takes the
    # growth-rate check of the cone's cases, here made to call every rate
    # flat (_FLAT huge), so it must come out unresolved, its note naming both
    from analysis.validate import search

    monkeypatch.setattr(search, "_FLAT", 1e9)
    c = validate_boundaries([MK("path", "human")], model="full", resolution=0.1,
                            points=4, max_samples=200,
                            human=HumanModel.canonical()).cases[0]
    assert "no Floquet reference" in c.note and "flat envelope" in c.note
    assert not c.resolved


def test_bad_arguments():
    with pytest.raises(ValueError, match="model='x'"):
        validate_boundaries((), model="x")
    with pytest.raises(ValueError, match="floquet=1 must be True or False"):
        validate_boundaries((), model="full", floquet=1)
    with pytest.raises(ValueError, match="human= is only used with model='full'"):
        validate_boundaries((), human=HumanModel())
    with pytest.raises(ValueError, match="is not a HumanModel"):
        validate_boundaries((), model="full", human="arm")
    with pytest.raises(ValueError, match="cooperative"):
        operator_extras_effect([MK("path", "perfect")])
    with pytest.raises(ValueError, match="settle_s"):
        frozen_push_shift("rcm", HumanModel(), settle_s=2.0, horizon_s=1.0)
    with pytest.raises(ValueError, match="unknown design keywords"):
        arm_admittance_radius("rcm", force=2.0)
    with pytest.raises(ValueError, match="c_tau=1.5"):
        arm_admittance_radius("rcm", c_tau=1.5)
    with pytest.raises(ValueError, match="servo_delay=0.005 s is not a whole multiple"):
        arm_admittance_radius("path", servo_delay=0.005)
    with pytest.raises(ValueError, match="task='knee'"):
        arm_admittance_radius("knee")
    assert paper_design("rcm", "human")["c"] == 5.0  # the docstring's c


@pytest.mark.slow
def test_script_full_model(tmp_path, capsys):
    # in this process (tests/_programs.py): the refusals and the run below
    # (tests/test_validate.py::test_script_json starts the program in a new
    # interpreter)
    bad = run_program("validate.py", "--extras")
    assert bad.returncode == 2 and "--extras" in bad.stderr
    mod = program("validate.py")
    with pytest.raises(SystemExit) as exc:
        mod.main(["--no-floquet", "--out", str(tmp_path / "x")])
    assert exc.value.code == 2 and "--no-floquet: needs --model full" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "x")
    # --no-floquet: the sine path's Floquet references (most of the run's
    # CPU) are checked by test_floquet.py, not through this program;
    # --max-samples 1212: the sine path's cases on 4 curvature windows, not
    # 10 (40.4 s of motion, not 101 s: 2.5 s of CPU, not 4.5 s)
    ok = run_program("validate.py", "--model", "full", "--grid", "coarse",
                     "--resolution", "0.05", "--points", "4", "--no-plot", "--json",
                     "--no-floquet", "--max-samples", "1212", "--out", str(tmp_path))
    assert ok.returncode == 0, ok.stderr
    out = json.loads(ok.stdout)
    assert out["model"] == "full" and out["n_cases"] == 10
    assert out["n_floquet"] == 0 and out["max_horizon_s"] == pytest.approx(40.4)
    assert os.path.exists(tmp_path / "validation_full.csv")
    assert not os.path.exists(tmp_path / "validation.csv")
