"""scripts/fixture_kd.py: a built-in with parameters and a fixture defined
in a test module (tests/test_fixtures.py: Parabola) through the CLI.

References: the straight line's exact boundary from
analysis.stable_kd_intervals('path', 'perfect') (the per-task route; a
parabola's static loop is the line's); the circle's boundary differs from
it only through the moving frame's kappa (the circle's turn per tick
c F T / R), so it lies within 1e-3 of it."""

import json
import os
import subprocess
import sys

import pytest
from _programs import run_program

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir)
SCRIPT = os.path.join(ROOT, "scripts", "fixture_kd.py")


def _run(*args):
    env = dict(os.environ, PYTHONPATH=os.path.abspath(ROOT), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                          env=env, timeout=600, cwd=os.path.abspath(ROOT))


@pytest.fixture(scope="module")
def line_boundary():
    from analysis import stable_kd_intervals
    from models.params import paper_design

    kw = paper_design("path", "perfect")
    for k in ("k_d", "human_gain", "human_delay"):
        kw.pop(k)
    return stable_kd_intervals("path", "perfect", **kw).intervals[0][1]


@pytest.mark.slow
def test_user_module_fixture_through_the_cli(line_boundary):
    out = _run("--task", "tests.test_fixtures:Parabola", "--fixture-param", "a=3",
               "--simulate", "0.05", "--duration", "0.5", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    hi = data["stable_set"]["intervals"][0][1]
    assert hi == pytest.approx(line_boundary, rel=1e-9)
    sim = data["simulation"]
    assert not sim["diverged"] and abs(sim["error_end"][0]) < 0.5 * abs(sim["error_start"][0])


@pytest.mark.slow
def test_builtin_with_params_and_bad_names(line_boundary):
    # fixture_kd.py's main() in this process (tests/_programs.py); the test
    # above runs it in a new interpreter
    out = run_program("fixture_kd.py", "--task", "circle", "--fixture-param", "radius=0.02",
                      cwd=ROOT)
    assert out.returncode == 0, out.stderr
    hi = float(out.stdout.split("[0, ")[1].split(")")[0])
    assert hi != line_boundary and hi == pytest.approx(line_boundary, rel=1e-3)
    bad = run_program("fixture_kd.py", "--task", "banana", cwd=ROOT)
    assert bad.returncode == 2 and "task='banana'" in bad.stderr
    bad = run_program("fixture_kd.py", "--task", "circle", "--fixture-param", "radius=-1",
                      cwd=ROOT)
    assert bad.returncode == 2 and "radius=-1" in bad.stderr


@pytest.mark.parametrize("name", ["parabola", "point", "circle"])
def test_simulator_validates_the_linear_boundary(name):
    """The nonlinear simulator (independent of the linearisation: Newton on
    the geometry, the law of models/fixture.py) decays 10 % inside the
    linear boundary and grows 10 % outside; the parabola is the user's own
    fixture of tests/test_fixtures.py."""
    from analysis.fixture_stability import validate_fixture_boundary
    from models.fixtures import Circle, Point
    from tests.test_fixtures import Parabola

    fx = {"parabola": Parabola(3.0), "point": Point(), "circle": Circle(0.02)}[name]
    res = validate_fixture_boundary(fx, factor=0.1, duration=3.0)
    assert res["ratio_inside"] < 0.1 and res["ratio_outside"] > 3.0
    assert res["agrees"]
