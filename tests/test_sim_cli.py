"""Tests of the simulator's command line, scripts/simulate.py.

The JSON output is checked against the library run with the same arguments
(models.simulate.simulate) and against the one-object contract; bad
arguments must exit with status 2 and a one-line message naming the option.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from _programs import program, run_program

from models.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "simulate.py"


CLI = program("simulate.py")


def _run_json(capsys, *args):
    assert CLI.main(list(args) + ["--json", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1  # exactly one JSON object on stdout
    return json.loads(out)


def test_json_matches_the_library(capsys):
    d = _run_json(capsys, "--task", "rcm", "--user", "perfect", "--k-d", "0.5",
                  "--c-tau", "0", "--revolutions", "0.5", "--initial-error",
                  "0.02")
    for key in ("mean_error", "max_error", "final_error", "error_unit",
                "duration_s", "diverged"):
        assert key in d
    r = simulate("rcm", "perfect", k_d=0.5, c_tau=0.0, revolutions=0.5,
                 initial_error=0.02, progress=False)
    assert d["error_unit"] == "rad"
    assert d["mean_error"] == float(r.metrics["mean_error"])
    assert d["final_error"] == float(r.metrics["final_error"])
    assert d["duration_s"] == float(r.time[-1])
    assert d["diverged"] is False
    assert d["parameters"]["k_d"] == 0.5


def test_json_path_task_and_canonical_options(capsys):
    d = _run_json(capsys, "--task", "path", "--user", "human", "--k-d", "0.08",
                  "--c-tau", "0.3", "--duration", "0.5", "--seed", "3",
                  "--canonical", "--human-gain", "100", "--servo-delay", "0")
    assert d["error_unit"] == "m"
    assert d["parameters"]["human_gain"] == 100.0
    assert d["parameters"]["servo_delay"] == 0.0
    assert d["duration_s"] == pytest.approx(0.5)
    assert {"area_px", "mean_distance_m"} <= set(d)


def test_human_readable_output(capsys):
    assert CLI.main(["--task", "path", "--user", "perfect", "--k-d", "0.1",
                     "--c-tau", "0.3", "--duration", "0.2", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "error (m)" in out and "area" in out


@pytest.mark.parametrize("args, option", [
    (["--k-d", "1.2"], "--k-d"),
    (["--c-tau", "1.5"], "--c-tau"),
    (["--servo-delay", "0.005"], "--servo-delay"),
    (["--sensor-period", "0.021"], "--sensor-period"),
    (["--sensor-period", "0.02"], "--sensor-latency"),
    (["--servo-period", "-1"], "--servo-period"),
    (["--revolutions", "2"], "--revolutions"),
    (["--duration", "-3"], "--duration"),
    (["--k-d", "abc"], "--k-d"),
    (["--seed", "-4"], "--seed"),
    (["--duration", "1", "--revolutions", "2"], "--revolutions"),
])
def test_bad_arguments_exit_2_with_one_line(capsys, args, option):
    base = {"--task": "path", "--user": "human", "--k-d": "0.1", "--c-tau": "0.3"}
    argv = []
    for k, v in base.items():
        if k not in args:
            argv += [k, v]
    with pytest.raises(SystemExit) as exc:
        CLI.main(argv + args + ["--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert option in err


def test_script_runs_as_a_program():
    ok = subprocess.run(
        [sys.executable, str(SCRIPT), "--task", "rcm", "--user", "human",
         "--k-d", "0.08", "--c-tau", "0.3", "--duration", "0.3", "--json"],
        capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert ok.returncode == 0, ok.stderr
    d = json.loads(ok.stdout)
    assert d["error_unit"] == "rad" and d["diverged"] is False
    # the refusal in this process (tests/_programs.py)
    bad = run_program("simulate.py", "--task", "banana", "--user", "human",
                      "--k-d", "0.08", "--c-tau", "0.3", cwd=ROOT)
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "--task" in bad.stderr


def test_reproduce_paper_replaces_only_its_readme_section(tmp_path):
    # another helper appends its own section below ours: it must survive
    rp = program("reproduce_paper.py")
    readme = tmp_path / "README.md"
    readme.write_text("# title\n\n" + rp.SECTION + "\n\nold text\n\n"
                      "## Analysis\n\nkeep me\n")
    rp._replace_section(readme, rp.SECTION + "\n\nnew text\n")
    text = readme.read_text()
    assert "new text" in text and "old text" not in text
    assert text.index("new text") < text.index("## Analysis")
    assert text.endswith("## Analysis\n\nkeep me\n")
    fresh = tmp_path / "other.md"
    rp._replace_section(fresh, rp.SECTION + "\n\nfirst\n")
    assert rp.SECTION in fresh.read_text()
    # table CSV: exactly the required columns
    table = dict(c_tau=[0.0, 0.3], time_mean_s=[1.0, 2.0], time_std_s=[0.1, 0.2],
                 error_mean_px=[3.0, 4.0], error_std_px=[0.5, 0.6])
    rp._write_table(tmp_path / "t.csv", table)
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0] == "c_tau,time_mean_s,time_std_s,error_mean_px,error_std_px"
    assert lines[2] == "0.3,2.000,0.200,4.0,0.6"


def test_k_d_and_c_tau_default_to_the_paper_design(capsys):
    """Regression (issue 10): --k-d and --c-tau were required, against the
    README's "options left out take the documented defaults"."""
    from models.params import paper_design

    d = _run_json(capsys, "--task", "path", "--user", "perfect", "--duration", "0.5")
    p = paper_design("path", "perfect")
    assert d["parameters"]["k_d"] == p["k_d"] == 0.055
    assert d["parameters"]["c_tau"] == p["c_tau"]
    r = simulate("path", "perfect", duration=0.5, progress=False)
    assert d["mean_error"] == float(r.metrics["mean_error"])


def test_unstable_design_reports_its_limit_cycle(capsys):
    """Regression (issue 10): k_d 0.3 on the path printed 'diverged false'
    and nothing else; the linear loop's spectral radius there is 1.3132 (the
    roots of the frame polynomial z^3 - z^2 + 9 T a z + T a, test_runcheck)."""
    import numpy as np

    assert CLI.main(["--task", "path", "--user", "perfect", "--k-d", "0.3",
                     "--path", "line", "--initial-error", "2e-5",
                     "--duration", "12", "--json", "--no-progress"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    g = 0.3 / 0.7
    Ta = 0.004 * 0.7 * 2.0 * 22360.679774997898 * g / 300
    rho = max(abs(np.roots([1, -1, 9 * Ta, Ta])))
    assert d["diverged"] is False and d["verdict"] == "limit_cycle"
    assert d["linear_stable"] is False
    assert d["linear_spectral_radius"] == pytest.approx(rho, rel=1e-9)
    assert d["limit_cycle"]["frequency_hz"] == pytest.approx(4.72, rel=0.01)
    assert d["limit_cycle"]["amplitude"] > 0
    assert "warning" in cap.err and "UNSTABLE" in cap.err
    # the text output says it on stdout
    assert CLI.main(["--task", "path", "--user", "perfect", "--k-d", "0.3",
                     "--path", "line", "--initial-error", "2e-5",
                     "--duration", "12", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "LIMIT CYCLE" in out and "UNSTABLE" in out


def test_stable_design_says_settled(capsys):
    d = _run_json(capsys, "--task", "path", "--user", "perfect", "--path", "line",
                  "--initial-error", "2e-5", "--duration", "12")
    assert d["verdict"] == "settled" and d["linear_stable"] is True
    assert d["limit_cycle"] is None
