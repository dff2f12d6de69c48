"""Bounded work and library inputs (issue 11).

Every valid but enormous input is refused up front with a ValueError naming
the argument and its allowed range (or the CLI exits 2 naming the option),
and the shared checkers of ``models._checks`` refuse what is not a number.
The reference values are the definitions themselves: a whole tick count is
an integer, a string is not a number, ``10 s / (1/300 s)`` is 3000 ticks.
"""

import math
import re
import os

import numpy as np
import pytest

import symbolic
from models import fixture_velocity, kernel, span
from models._checks import (
    broadcast_shapes_named,
    check_callback,
    check_flag,
    check_int,
    check_range,
    real_array,
    whole_multiple,
)
from models.params import paper_design
from symbolic.plants import ENTRY_MAX
from symbolic.timing import MAX_LOOP_ORDER, structure_of

from _programs import run_program


def _cli(script, *args, timeout=120, process=False):
    """``python scripts/SCRIPT ARGS``: its exit code, stdout and stderr
    (tests/_programs.run_program: by default in this process; every program
    here also has a real subprocess test, ``process=True`` below, or in the
    program's own test file)."""
    return run_program(script, *args, timeout=timeout, process=process)


def _plant(task="path", user="human", **kw):
    p = paper_design(task, user)
    p.update(kw)
    return symbolic.plant_arrays(task, user, **p)


# ------------------------------------------------------------ shared checkers
@pytest.mark.parametrize("value", ["0.004", b"1", None, True, np.bool_(False), 1 + 1j,
                                   np.array(["1"]), np.array([True, False])])
def test_check_range_refuses_what_is_not_a_real_number(value):
    with pytest.raises(ValueError, match=r"^c=.* must be a real number"):
        check_range(value, "c", 0.0, None, lo_open=True, hi_open=True)


def test_check_range_of_a_float_is_the_array_path():
    """A Python float takes a scalar path (models._checks._float_in_range);
    reference: the same value as a 0-d array, which takes the array passes.
    Same accept/refuse verdict, same message, same 0-d float64 result, on
    values at and next to every bound, signed zeros, inf and NaN, with
    float, int, numpy and None bounds, open and closed."""
    tiny = 5e-324
    values = [0.0, -0.0, 1.0, -1.0, 0.5, tiny, -tiny, 1.0 + 2.2e-16, 1.0 - 1.1e-16,
              1e308, -1e308, math.inf, -math.inf, math.nan, 2.0 ** 60, 3.0]
    bounds = [None, 0.0, -0.0, 1, np.float64(0.5), 2 ** 60, -math.inf, math.inf]
    seen = 0
    for v in values:
        for lo in bounds:
            for hi in bounds:
                for lo_open in (False, True):
                    for hi_open in (False, True):
                        kw = dict(lo_open=lo_open, hi_open=hi_open, unit="s")
                        try:
                            ref = check_range(np.array(v), "x", lo, hi, **kw)
                        except ValueError as exc:
                            with pytest.raises(ValueError) as got:
                                check_range(v, "x", lo, hi, **kw)
                            assert str(got.value) == str(exc), (v, lo, hi, kw)
                            continue
                        out = check_range(v, "x", lo, hi, **kw)
                        seen += 1
                        assert out.shape == () and out.dtype == np.float64
                        assert np.array_equal(out, ref) and \
                            math.copysign(1, out[()]) == math.copysign(1, ref[()])
    assert seen > 500  # both verdicts met


def test_real_array_refuses_strings_booleans_and_ragged_input():
    for bad in ("ab", [True, False], [1.0, "2"], None, [[1.0], [1.0, 2.0]]):
        with pytest.raises(ValueError, match=r"^f.* must be a real number or array"):
            real_array(bad, "f")
    assert real_array([1, 2], "f").dtype == float


def test_check_int_flag_and_callback():
    assert check_int(4.0, "n", 2, 10) == 4 and check_int(np.int64(7), "n", 2, 10) == 7
    for bad, text in ((2.5, "n=2.5 must be an integer in [2, 10]"),
                      (True, "n=True must be an integer"), ("3", "n='3' must be an integer"),
                      (11, "n=11 is outside [2, 10]"), (float("nan"), "n=nan"),
                      (12.0, "n=12.0 is outside [2, 10]"),
                      (1e300, "n=1e+300 is outside [2, 10]"),
                      (np.int64(-3), "n=-3 is outside [2, 10]")):
        with pytest.raises(ValueError, match=re.escape(text)):
            check_int(bad, "n", 2, 10)
    with pytest.raises(ValueError, match="progress='yes' must be True or False"):
        check_flag("yes", "progress")
    with pytest.raises(ValueError, match="progress='yes' must be None, True, False or a"):
        check_callback("yes", "progress")
    assert check_callback(print, "progress") is print


def test_broadcast_error_names_every_argument():
    with pytest.raises(ValueError, match=r"batch shapes do not broadcast: f \(3,\), c \(4,\)"):
        broadcast_shapes_named(f=(3,), c=(4,))


# ------------------------------------------------------------- the fixture law
@pytest.mark.parametrize("kw, text", [
    (dict(c="0.004"), "c='0.004' must be a real number"),
    (dict(c=None), "c=None must be a real number"),
    (dict(c_tau="0.3"), "c_tau='0.3' must be a real number"),
])
def test_fixture_velocity_refuses_strings_and_none(kw, text):
    args = dict(c=0.004, c_tau=0.3)
    args.update(kw)
    with pytest.raises(ValueError, match=text):
        fixture_velocity([2.0, 0.0], [1.0, 0.0], **args)


def test_fixture_batch_shape_mismatch_names_the_arguments():
    # numpy's message was "Mismatch is between arg 0 ... and arg 3"
    with pytest.raises(ValueError, match=r"f \(3,\), D \(\), c \(4,\)"):
        fixture_velocity(np.ones((3, 2)), [1.0, 0.0], c=np.full(4, 0.004), c_tau=0.3)
    with pytest.raises(ValueError, match=r"u \(3,\), c \(\), c_tau \(\), k_d \(4,\)"):
        fixture_velocity(np.ones((3, 2)), [1.0, 0.0], np.ones((3, 2)), c=0.004,
                         c_tau=0.3, k_d=np.full(4, 0.5))


def test_projections_refuse_booleans_and_empty_directions():
    with pytest.raises(ValueError, match="D=array.*dtype bool"):
        kernel(np.array([True, False]))
    with pytest.raises(ValueError, match=r"D has shape \(0,\): it needs at least one row"):
        span([])
    with pytest.raises(ValueError, match="rtol='a' must be a real number"):
        span([1.0, 0.0], rtol="a")
    # zero directions (n = 0) stay the zero projection, as before
    assert np.array_equal(span(np.zeros((3, 0))), np.zeros((3, 3)))


# ------------------------------------------------------------- timing bounds
def test_whole_tick_check_tolerance_is_capped_in_ticks():
    # 1e6 s + 1 ms is 3e8 + 0.3 ticks of 1/300 s: an uncapped relative
    # tolerance of 1e-9 let it through as "whole"; 0.3 tick is not whole.
    with pytest.raises(ValueError, match="not a whole multiple"):
        whole_multiple(1e6 + 1e-3, 1 / 300, name="human_delay", unit_name="servo_period")
    assert whole_multiple(1 / 30, 1 / 300, name="s", unit_name="T") == 10
    assert whole_multiple(3000 / 300, 1 / 300, name="s", unit_name="T") == 3000
    # the cap: 2e6 + 1e-5 ticks is off by 1e-5 > 1e-6 tick (relative 5e-12)
    with pytest.raises(ValueError, match="at most 1e-06 tick"):
        whole_multiple(2e6 + 1e-5, 1.0, name="s", unit_name="T")
    with pytest.raises(ValueError, match="is 11 times T=1 s .allowed: at most 10"):
        whole_multiple(11.0, 1.0, name="s", unit_name="T", maximum=10)
    # a huge whole value is reported by its ratio, not a 300-digit integer
    with pytest.raises(ValueError, match=r"is 3e\+302 times servo_period") as err:
        whole_multiple(1e300, 1 / 300, name="human_delay", unit_name="servo_period",
                       maximum=3000)
    assert len(str(err.value)) < 120


@pytest.mark.parametrize("kw, name, ticks", [
    (dict(human_delay=10.0), "human_delay", 3000),            # issue 11: 1.5 GB
    (dict(human_delay=1e6), "human_delay", 300_000_000),      # issue 11: 639 PiB
    (dict(servo_period=1e-3, servo_delay=1e-3, sensor_period=0.033,
          sensor_latency=0.033, human_delay=3.0), "human_delay", 3000),  # 2.3 GB
    (dict(sensor_latency=30.0), "sensor_latency", 9000),
    (dict(sensor_period=10.0, sensor_latency=0.0), "sensor_period", 3000),
])
def test_loop_order_above_the_cap_is_refused_naming_the_keyword(kw, name, ticks):
    with pytest.raises(ValueError, match=rf"^{name}=.* is {ticks} ticks .*at most "
                                         rf"{MAX_LOOP_ORDER}"):
        _plant(**kw)


def test_loop_order_at_the_cap_is_accepted():
    # d = 1, m = 598 error-line states: 1 + 1 + 598 = 600 states
    st = structure_of(servo_period=1e-3, servo_delay=1e-3, human_delay=0.598)
    assert st.n_states == MAX_LOOP_ORDER
    with pytest.raises(ValueError, match="601 states"):
        structure_of(servo_period=1e-3, servo_delay=1e-3, human_delay=0.599)


# ---------------------------------------------------------- magnitude bounds
@pytest.mark.parametrize("kw, name", [
    (dict(arm_stiffness=1e300), "arm_stiffness"),
    (dict(arm_stiffness=1e40), "arm_stiffness"),
    (dict(force=1e300), "force"),
    (dict(c=1e200), "c"),
    (dict(human_gain=1e300), "human_gain"),
])
def test_overflowing_loop_is_refused_naming_the_keyword(kw, name):
    with pytest.raises(ValueError, match=rf"^{name}=.* makes the loop matrices overflow"):
        _plant(**kw)


def test_large_but_representable_loop_is_accepted():
    # 1e12 N: the extreme-gain case must still be analysable
    pa = _plant("path", "perfect", force=1e12, k_d=1e-13)
    assert np.all(np.isfinite(pa.A)) and np.max(np.abs(pa.A)) <= ENTRY_MAX


def test_cli_names_the_option_of_an_overflowing_loop():
    r = _cli("margins.py", "--task", "path", "--user", "human", "--arm-stiffness", "1e300")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "error: --arm-stiffness: arm_stiffness=1e+300 N/m" in r.stderr  # was "SVD ..."


# ------------------------------------------------------------------ root locus
def test_root_locus_n_is_an_integer_in_range():
    from analysis import kd_root_locus
    from analysis.rootlocus import MAX_POINTS

    for bad in (2.5, 10**7, True, "400"):
        with pytest.raises(ValueError, match=r"^n="):
            kd_root_locus("path", "perfect", n=bad)
    assert MAX_POINTS == 10_000


def test_root_locus_cli_bounds_n_and_survives_huge_gain(tmp_path):
    r = _cli("root_locus.py", "--task", "path", "--user", "human", "--n", "10000000",
             "--out", str(tmp_path / "a.png"))
    assert r.returncode == 2 and "--n: n=10000000 is outside [2, 10000]" in r.stderr
    r = _cli("root_locus.py", "--task", "path", "--user", "human", "--force", "1e300",
             "--out", str(tmp_path / "b.png"))
    assert r.returncode == 2 and "error: --force: force=1e+300 N" in r.stderr


def test_root_locus_falls_back_to_eigenvalues_when_control_overflows():
    # c = 1e40 m/(N s): python-control's transfer-function polynomials
    # overflow ("Array must not contain infs or NaNs"); the eigenvalues do not
    from analysis import kd_root_locus

    rl = kd_root_locus("path", "human", n=8, c=1e40)
    assert rl.method == "eigvals" and np.all(np.isfinite(rl.poles))


# -------------------------------------------------- analysis entry points
def test_batch_chunk_must_be_an_integer():
    from analysis import stable_kd_intervals_batch

    with pytest.raises(ValueError, match=r"chunk=1.5 must be an integer in \[1, inf\)"):
        stable_kd_intervals_batch("path", "perfect", chunk=1.5, force=np.array([1.0, 2.0]))


def test_recommend_kd_bounds_the_force_grid():
    from analysis import recommend_kd
    from analysis.design import MAX_FORCES

    with pytest.raises(ValueError, match=rf"n_forces=1000000 is outside \[2, {MAX_FORCES}\]"):
        recommend_kd("path", "perfect", n_forces=10**6)
    with pytest.raises(ValueError, match="n_forces=2.5 must be an integer"):
        recommend_kd("path", "perfect", n_forces=2.5)


def test_kd_schedule_refuses_string_forces():
    from analysis import kd_schedule

    with pytest.raises(ValueError, match="forces='2' must be a real number"):
        kd_schedule("path", "human", forces="2")


@pytest.mark.parametrize("kw, text", [
    (dict(max_samples=1e9), r"max_samples=1000000000.0 is outside \[100, 200000\]"),
    (dict(max_samples=2.5e3 + 0.5), "max_samples=2500.5 must be an integer"),
    (dict(resolution=1e-300), r"resolution=1e-300 is outside \[1e-06, 0.1\]"),
    (dict(resolution="0.01"), "resolution='0.01' must be a real number"),
    (dict(points=True), "points=True must be an integer"),
    (dict(progress="yes"), "progress='yes' must be None or a callable"),
])
def test_validate_boundaries_refuses_bad_options_up_front(kw, text):
    from analysis import validate_boundaries

    with pytest.raises(ValueError, match=text):
        validate_boundaries((), **kw)


def test_validate_boundaries_cases_must_be_a_sequence():
    from analysis import validate_boundaries

    with pytest.raises(ValueError, match="cases=3 must be a sequence of ValidationCase"):
        validate_boundaries(3)


def test_validate_cli_resolution_bound():
    r = _cli("validate.py", "--resolution", "1e-300", "--out", os.devnull + "_x")
    assert r.returncode == 2
    assert "--resolution: resolution=1e-300 is outside [1e-06, 0.1]" in r.stderr


def test_certify_box_names_an_empty_box():
    from analysis import certify_box

    with pytest.raises(ValueError, match=r"box=\{\} is empty: give at least one"):
        certify_box("path", "human", k_d=0.08, box={})
    with pytest.raises(ValueError, match=r"box\['force'\]=\('1', '2'\) must be a pair"):
        certify_box("path", "perfect", k_d=0.05, box={"force": ("1", "2")})


# ------------------------------------------------------------------ gain maps
def test_gain_map_bounds_axes_and_cells():
    from analysis.gainmap import MAX_AXIS_CELLS, MAX_CELLS, gain_map

    with pytest.raises(ValueError, match=rf"x: n=100000 is outside \[2, {MAX_AXIS_CELLS}\]"):
        gain_map("path", "perfect", x=("force", 1.0, 10.0, 100_000), y=("k_d", 0, 0.4, 2))
    with pytest.raises(ValueError, match=rf"4002000 cells \(allowed: at most {MAX_CELLS}"):
        gain_map("path", "perfect", x=("force", 1.0, 10.0, 2001), y=("k_d", 0, 0.4, 2000))
    with pytest.raises(ValueError, match="x: n=2.5 must be an integer"):
        gain_map("path", "perfect", x=("force", 1.0, 10.0, 2.5), y=("k_d", 0, 0.4, 2))


def test_loop_spectral_radius_refuses_a_string_progress_and_string_numbers():
    from analysis import loop_spectral_radius

    with pytest.raises(ValueError, match="progress='yes' must be None or a callable"):
        loop_spectral_radius("path", "perfect", k_d=[0.1, 0.2], progress="yes")
    with pytest.raises(ValueError, match="k_d='0.1' must be a real number"):
        loop_spectral_radius("path", "perfect", k_d="0.1")
    with pytest.raises(ValueError, match=r"batch shapes do not broadcast: .*k_d \(3,\)"):
        loop_spectral_radius("path", "perfect", k_d=[0.1, 0.2, 0.3], force=[1.0, 2.0])


@pytest.mark.parametrize("args, text", [
    (["--x", "force", "1", "10", "100000"], "--x force: n=100000 is outside [2, 4000]"),
    (["--n", "100000"], "--n: n=100000 is outside [2, 4000]"),
    (["--x", "force", "1", "10", "4000", "--y", "k_d", "0", "0.4", "2000"],
     "8000000 cells (allowed: at most 4000000"),
    # an axis value refused by the model names the axis, not --human-delay
    (["--task", "path", "--user", "human", "--x", "human_delay", "0", "10", "5"],
     "--x human_delay: human_delay=10 s is 3000 ticks"),
])
def test_gain_map_cli_refuses_up_front(tmp_path, args, text):
    out = tmp_path / "maps"
    r = _cli("gain_map.py", *args, "--out", str(out), "--workers", "1")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-400:]
    assert text in r.stderr
    assert not out.exists() or not any(out.iterdir())


# ----------------------------------------------------------------- simulator
@pytest.mark.parametrize("kw, text", [
    (dict(task="path", user="human", force=1e300), r"^force=1e\+300 N with c=0.004 moves"),
    (dict(task="rcm", user="perfect", force=1e300), r"^force=1e\+300 N m with c=5 moves"),
    (dict(task="path", user="human", force=1e-300), r"^force=1e-300: at c F = "),
    (dict(task="path", user="perfect", c=1e-300), r"^c=1e-300: at c F = "),
    (dict(task="path", user="human", duration=1e300), r"^duration=1e\+300 s is 3e\+302 ticks"),
    (dict(task="path", user="human", duration=float("inf")), r"^duration=inf"),
    (dict(task="rcm", user="perfect", revolutions=1e9), r"^revolutions=1e\+09 take"),
    (dict(task="path", user="perfect", servo_period=1e-9, servo_delay=0.0,
          sensor_period=1e-9, sensor_latency=0.0), r"^servo_period=1e-09 s: the path"),
    (dict(task="path", user="human", human_delay=1e6), r"^human_delay=1e\+06 s is 300000000"),
    (dict(task="path", user="human", record_stride=2.5), r"^record_stride=2.5 must be an int"),
])
def test_simulate_refuses_unbounded_runs_naming_the_keyword(kw, text):
    from models.simulate import simulate

    with pytest.raises(ValueError, match=text):
        simulate(progress=False, **kw)


def test_simulate_limits_are_far_from_the_paper():
    from models.simulate import MAX_STEP, MAX_TICKS

    from models.simulate import DIVERGENCE_BOUND, MAX_MAGNITUDE

    for task in ("path", "rcm"):
        p = paper_design(task, "perfect")
        assert p["c"] * p["force"] * p["servo_period"] < 1e-2 * MAX_STEP
        h = paper_design(task, "human")
        bound = DIVERGENCE_BOUND[task]
        assert h["c"] * h["c_tau"] * h["human_gain"] * h["servo_period"] * bound < 1e-2 * MAX_STEP
        assert h["error_scale"] * bound < 1e-100 * MAX_MAGNITUDE
    # validate.py's longest horizon (MAX_SAMPLES frames of 10 ticks) fits
    from analysis.validate import MAX_SAMPLES

    assert 10 * MAX_SAMPLES <= MAX_TICKS


@pytest.mark.parametrize("args, text", [
    (["--task", "path", "--user", "human", "--force", "1e300"], "argument --force: force=1e+300"),
    (["--task", "path", "--user", "human", "--force", "1e-300"], "argument --force: force=1e-300"),
    (["--task", "path", "--user", "human", "--duration", "1e300"], "argument --duration:"),
    (["--task", "rcm", "--user", "perfect", "--revolutions", "1e9"], "argument --revolutions:"),
    # found by the session's CLI fuzzing: overflow tracebacks in the law
    (["--task", "path", "--user", "human", "--human-gain", "1e300"],
     "argument --human-gain: human_gain=1e+300"),
    (["--task", "path", "--user", "human", "--error-scale", "1e300"],
     "argument --error-scale: error_scale=1e+300"),
])
def test_simulate_cli_names_the_option(args, text):
    r = _cli("simulate.py", *args)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert text in r.stderr


# -------------------------------------------------------- bench, explain_paper
@pytest.mark.parametrize("script, args, text", [
    ("bench.py", ["--sim-duration", "inf"], "--sim-duration: sim_duration=inf is outside (0, 120]"),
    ("bench.py", ["--sim-duration", "1e300"], "sim_duration=1e+300 is outside (0, 120]"),
    ("bench.py", ["--map-n", "100000"], "--map-n: map_n=100000 is outside [2, 2000]"),
    ("bench.py", ["--maps-repeat", "0"], "--maps-repeat=0 is outside [1, inf)"),
    ("explain_paper.py", ["--duration", "1e300", "--no-figures"],
     "--duration: duration=1e+300 is outside (0, 600]"),
    ("explain_paper.py", ["--locus-points", "10000000", "--no-figures"],
     "--locus-points: locus_points=10000000 is outside [10, 10000]"),
])
def test_script_durations_and_sizes_are_bounded_up_front(script, args, text):
    # bench.py's one real subprocess here (the others have theirs elsewhere)
    r = _cli(script, *args, process=script == "bench.py" and "inf" in args)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert text in r.stderr


def test_huge_human_delay_is_refused_by_every_analysis_cli(tmp_path):
    # issue 11: "--human-delay 1e6" was a 639 PiB allocation in stable_kd,
    # margins, root_locus and gain_map; every one now exits 2 naming it.
    # In this process (_cli; each program's new-interpreter test is in its
    # own test file: tests/test_analysis_cli.py, tests/test_gainmap.py)
    common = ["--task", "path", "--user", "human", "--human-delay", "1e6"]
    for script, extra in (("stable_kd.py", []), ("margins.py", ["--k-d", "0.08"]),
                          ("root_locus.py", ["--out", str(tmp_path / "rl.png")]),
                          ("gain_map.py", ["--out", str(tmp_path / "gm"), "--workers", "1"])):
        r = _cli(script, *common, *extra)
        err = r.stderr
        assert r.returncode == 2, (script, err[-300:])
        assert "Traceback" not in err
        assert "--human-delay: human_delay=1e+06 s is 300000000 ticks" in err, script


@pytest.mark.parametrize("func", ["stable_kd_intervals", "margins", "kd_root_locus"])
def test_no_linalg_or_memory_error_escapes_at_extreme_keywords(func):
    # issue 11: "SVD did not converge" (LinAlgError) and 639 PiB
    # (MemoryError) escaped; each is now a ValueError naming the keyword
    import analysis

    f = getattr(analysis, func)
    extra = {"k_d": 0.08} if func == "margins" else {"n": 4} if func == "kd_root_locus" else {}
    for kw, name in ((dict(arm_stiffness=1e300), "arm_stiffness"),
                     (dict(human_delay=1e6), "human_delay"),
                     (dict(force=1e300), "force")):
        with pytest.raises(ValueError, match=rf"^{name}="):
            f("path", "human", **kw, **extra)
