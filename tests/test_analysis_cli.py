"""Command lines scripts/stable_kd.py, scripts/margins.py, scripts/root_locus.py.

root_locus.py in a real subprocess (its one new-interpreter test); the
others through the scripts' ``main(argv)`` in this process
(tests/_programs.py: a new interpreter's start is 0.4-0.7 s of CPU).
stable_kd.py and margins.py start in new interpreters in
tests/test_fixture_user_module.py (the user's module found from the working
folder and from PYTHONPATH) and in tests/test_bench.py's smoke run (their
cold starts, exit 0 required).
"""

import json
import math
import os
import subprocess
import sys

import pytest
from _programs import program, run_program

from analysis import _cli
from analysis.margins import margins
from analysis.stability import stable_kd_intervals

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
T = 1.0 / 300.0


def _kappa(age, alpha=5.0 * 0.2 * T):
    """The rotation factor of the cone's error frame, kappa(A) = (sin((A + 1) alpha)
    - sin(A alpha)) / alpha with alpha = c F T and A ticks from the sample to
    the application (hand derivation in tests/test_symbolic_rotating_frame.py)."""
    return (math.sin((age + 1) * alpha) - math.sin(age * alpha)) / alpha


#: The cone's default k_d boundary: T a kappa(1) = 1 with T a = g / 300.
KD_CONE = (300 / _kappa(1)) / (1 + 300 / _kappa(1))


def _run(script, *args):
    return subprocess.run([sys.executable, os.path.join(ROOT, "scripts", script), *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_stable_kd_json():
    # --task and --user alone: the paper's defaults; closed form
    # T a kappa(1) < 1
    r = run_program("stable_kd.py", "--task", "rcm", "--user", "perfect", "--json",
                    cwd=ROOT)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    out = json.loads(lines[0])
    assert out["method"] == "d-decomposition" and out["tolerance"] == 1e-9
    assert out["intervals"] == [[0.0, pytest.approx(KD_CONE, abs=1e-12)]]


def test_margins_json():
    # the cone without servo delay at T a kappa(0) = 0.5: gain margin 4
    # (the z = -1 crossing python-control misses), same as the library
    g = 0.5 / (T * 5.0 * 0.2 * _kappa(0))
    k_d = g / (1 + g)
    r = run_program("margins.py", "--task", "rcm", "--user", "perfect", "--servo-delay", "0",
                    "--k-d", repr(k_d), "--json", cwd=ROOT)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for key in ("stable", "gain_margin", "phase_margin_deg", "delay_margin_s", "kd_max"):
        assert key in out
    assert out["stable"] is True
    assert out["gain_margin"] == pytest.approx(4.0, rel=1e-12)
    ref = margins("rcm", "perfect", servo_delay=0.0, k_d=k_d)
    assert out["kd_max"] == ref.kd_max
    assert out["phase_margin_deg"] == pytest.approx(ref.phase_margin_deg, rel=1e-12)
    assert out["lower_gain_margin"] is None  # None/null: no lower crossing


def test_margins_unstable_first_line_stderr_and_require_stable(capsys):
    # the cone's autonomous gain on the path: spectral radius 1.97 (the
    # exact stable set of path/perfect ends at k_d = 0.1917, issue 10)
    mod = program("margins.py")
    argv = ["--task", "path", "--user", "perfect", "--k-d", "0.5"]
    assert mod.main(argv) == 0  # computed: exit 0 (documented)
    out, err = capsys.readouterr()
    assert out.splitlines()[0].startswith("UNSTABLE: path/perfect, k_d = 0.5")
    assert "UNSTABLE" in err
    assert mod.main(argv + ["--require-stable"]) == 1
    capsys.readouterr()
    assert mod.main(argv + ["--json"]) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["verdict"] == "UNSTABLE" and d["stable"] is False and d["verified"] is False
    assert "UNSTABLE" in err
    # a stable design: exit 0 with or without --require-stable, nothing on stderr
    ok = ["--task", "rcm", "--user", "perfect", "--require-stable", "--json"]
    assert mod.main(ok) == 0
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert d["verdict"] == "stable" and d["verified"] is True and err == ""
    assert "control" not in d  # python-control's raw figures only with --control
    assert "Exit status" in mod.__doc__ and "--require-stable" in mod.__doc__


@pytest.mark.slow
def test_margins_control_flags():
    # the z = -1 crossing python-control 0.10.2 misses: its gm is flagged.
    # In this process (tests/_programs.py), as test_margins_json
    g = 0.5 / (T * 5.0 * 0.2 * _kappa(0))
    r = run_program("margins.py", "--task", "rcm", "--user", "perfect", "--servo-delay", "0",
             "--k-d", repr(g / (1 + g)), "--json", "--control")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    gm = out["control"]["gm"]
    assert gm["vfstab"] == pytest.approx(4.0, rel=1e-12)
    if gm["agrees"]:
        pytest.skip("python-control finds the z = -1 crossing in this version")
    assert gm["python_control"] is None and "gm" in out["control_disagrees"]
    assert out["control"]["pm"]["agrees"] is True


@pytest.mark.slow
def test_root_locus_png_subprocess(tmp_path):
    png = tmp_path / "sub" / "rl.png"
    r = _run("root_locus.py", "--task", "rcm", "--user", "perfect", "--n", "50",
             "--out", str(png), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["out"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [name for name in os.listdir(png.parent)] == ["rl.png"]  # no temp left
    (k, z), = out["crossings"]
    assert k == pytest.approx(KD_CONE, abs=1e-12)


@pytest.mark.parametrize("script,argv,option", [
    ("stable_kd.py", ["--task", "rcm", "--user", "perfect", "--servo-delay", "0.005"],
     "--servo-delay"),
    ("stable_kd.py", ["--task", "path", "--user", "perfect", "--c-tau", "1.3"], "--c-tau"),
    ("stable_kd.py", ["--task", "knee", "--user", "perfect"], "--task"),
    ("margins.py", ["--task", "path", "--user", "human", "--servo-period", "-0.01"],
     "--servo-period"),
    ("margins.py", ["--task", "path", "--user", "human", "--k-d", "1.0"], "--k-d"),
    ("margins.py", ["--task", "path", "--user", "perfect", "--human-gain", "3"],
     "--human-gain"),
    ("root_locus.py", ["--task", "rcm", "--user", "human", "--sensor-latency", "0.001"],
     "--sensor-latency"),
    ("root_locus.py", ["--task", "rcm", "--user", "human", "--force", "abc"], "--force"),
    ("stable_kd.py", ["--task", "rcm", "--user", "perfect", "--arm-mass", "0.5"],
     "--arm-mass"),
    ("margins.py", ["--task", "rcm", "--user", "human", "--arm-stiffness", "-1"],
     "--arm-stiffness"),
    ("stable_kd.py", ["--task", "rcm", "--user", "human", "--arm-mass", "0.5",
                      "--lever-arm", "0"], "--lever-arm"),
])
def test_invalid_values_exit_2_naming_the_option(script, argv, option, capsys):
    mod = program(script)
    with pytest.raises(SystemExit) as exc:
        mod.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert option in err[-1] and "error" in err[-1]


def test_text_output_in_process(capsys):
    mod = program("stable_kd.py")
    assert mod.main(["--task", "path", "--user", "perfect"]) == 0
    text = capsys.readouterr().out
    ref = stable_kd_intervals("path", "perfect").intervals[0][1]
    assert f"{ref:.9f}" in text


def test_cli_helpers():
    assert _cli.option_for("c_tau") == "--c-tau" and _cli.option_for("nope") is None
    assert _cli.name_option("k_d=1 is outside [0, 1)") == "--k-d: k_d=1 is outside [0, 1)"
    assert _cli.json_safe({"a": math.inf, "b": [1.5, math.nan], "c": (1, True)}) == \
        {"a": None, "b": [1.5, None], "c": [1, True]}
    json.loads(_cli.dumps({"x": float("inf")}))


def test_arm_options_in_process(capsys):
    # reference: the library call with the same keywords
    mod = program("stable_kd.py")
    arm = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)
    argv = ["--task", "path", "--user", "human", "--arm-mass", "0.554",
            "--arm-damping", "6.45", "--arm-stiffness", "135", "--json"]
    assert mod.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    ref = stable_kd_intervals("path", "human", **arm).intervals
    assert out["intervals"] == [[pytest.approx(a, abs=1e-12), pytest.approx(b, abs=1e-12)]
                                for a, b in ref]
    assert ref[0][1] != stable_kd_intervals("path", "human").intervals[0][1]
    assert out["parameters"]["arm_mass"] == 0.554
    # on the cone the arm leaves no stable k_d
    assert mod.main(["--task", "rcm", "--user", "human", "--arm-mass", "0.554",
                     "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["intervals"] == []


def _path_frame_radius(k_d, F=2.0):
    """Spectral radius of the autonomous path's frame polynomial
    z^3 - z^2 + 9 T a z + T a (tests/test_gate.py), T a = T c (1 - c_tau) F s g."""
    import numpy as np

    Ta = T * 0.004 * 0.7 * F * 22360.679774997898 * k_d / (1 - k_d)
    return float(max(abs(np.roots([1, -1, 9 * Ta, Ta]))))


def test_stable_kd_places_the_design_k_d(capsys):
    """Regression (issue 10): stable_kd.py said nothing about the design's
    own k_d, so an unstable default went unnoticed."""
    mod = program("stable_kd.py")
    assert mod.main(["--task", "path", "--user", "perfect", "--k-d", "0.5", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)["design"]
    assert d["stable"] is False and d["piece"] is None and d["source"] == "given"
    assert d["spectral_radius"] == pytest.approx(_path_frame_radius(0.5), rel=1e-9)
    assert "UNSTABLE" in d["warning"] and "warning" in cap.err
    assert mod.main(["--task", "path", "--user", "perfect", "--k-d", "0.5"]) == 0
    assert "WARNING" in capsys.readouterr().out
    # the default (0.055) lies in the one piece (0, 0.19174)
    assert mod.main(["--task", "path", "--user", "perfect", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)["design"]
    assert d["stable"] is True and d["k_d"] == 0.055 and d["warning"] is None
    assert d["spectral_radius"] == pytest.approx(_path_frame_radius(0.055), rel=1e-9)
    assert cap.err == ""


def test_stable_kd_says_when_no_k_d_is_stable(capsys):
    # the cone with the documented arm has no stable k_d (issue 10); the
    # radius at the default is checked by eigenvalues of the closed loop
    mod = program("stable_kd.py")
    arm = ["--arm-mass", "0.554", "--arm-damping", "6.45", "--arm-stiffness", "135"]
    assert mod.main(["--task", "rcm", "--user", "human", *arm]) == 0
    out = capsys.readouterr().out
    assert "NO STABLE k_d" in out and "UNSTABLE" in out
    m = margins("rcm", "human", arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)
    assert not m.stable and f"{m.spectral_radius:.6f}" in out


def test_run_main_reads_a_signal_inside_a_failed_import(capsys):
    # Ctrl-C inside an import done on first use: CPython reports the C
    # extension's failed initialisation as an ImportError whose context is
    # the KeyboardInterrupt (seen with scipy.optimize's highspy); it is an
    # interrupt, not a traceback
    from analysis._cli import run_main
    from analysis.io import Terminated

    def interrupted_import():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ImportError("initialization failed")

    assert run_main(interrupted_import, "x.py") == 130
    assert capsys.readouterr().err == "x.py: interrupted (SIGINT); exit 130\n"

    def terminated_import():
        try:
            raise Terminated(15)
        except Terminated as exc:
            raise ImportError("initialization failed") from exc

    assert run_main(terminated_import, "x.py") == 143
    assert "terminated (signal 15); exit 143" in capsys.readouterr().err

    def plain_error():
        raise ValueError("a bug stays a traceback")

    with pytest.raises(ValueError, match="a bug"):
        run_main(plain_error, "x.py")

    def usage():
        raise SystemExit(2)

    with pytest.raises(SystemExit):
        run_main(usage, "x.py")


def test_exit_main_after_a_signal_flushes_and_skips_finalisation():
    # exit_main: after SIGINT the code is 130 with the pending stdout text
    # flushed, and the interpreter's shutdown (atexit, daemon threads) is
    # skipped - the atexit line below would be printed by a normal exit;
    # a normal return keeps sys.exit (atexit runs)
    prog = (
        "import atexit, sys\n"
        "from analysis._cli import exit_main\n"
        "atexit.register(lambda: print('atexit ran', file=sys.stderr))\n"
        "def main():\n"
        "    sys.stdout.write('partial result')\n"
        "    if sys.argv[1] == 'int':\n"
        "        raise KeyboardInterrupt\n"
        "    return 0\n"
        "exit_main(main, 'x.py')\n"
    )
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.dirname(__file__)))
    p = subprocess.run([sys.executable, "-c", prog, "int"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 130
    assert p.stdout == "partial result"
    assert p.stderr == "x.py: interrupted (SIGINT); exit 130\n"
    p = subprocess.run([sys.executable, "-c", prog, "ok"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 0 and p.stdout == "partial result"
    assert p.stderr == "atexit ran\n"
