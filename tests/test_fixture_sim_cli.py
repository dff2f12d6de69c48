"""``scripts/simulate.py --task FIXTURE --user human``: the generic nonlinear
simulator with the canonical operator (issue 14: the human user on the
generic simulator, through the command line).

References: the exact stable set of the same fixture and operator from the
linear model (``analysis.fixture_stability.fixture_stable_kd_intervals``,
independent of the simulator); the printed linear radius against
``analysis.spectral.loop_spectral_radius`` at the paper's cooperative
operator (``models.params.paper_design("path", "human")``).
"""

import json

import pytest
from _programs import run_program

TASK = ("--task", "circle", "--fixture-param", "radius=0.02")


def _run(*args):
    # simulate.py's main() in this process (tests/_programs.py);
    # tests/test_sim_cli.py::test_script_runs_as_a_program starts the program
    # in a new interpreter
    return run_program("simulate.py", *args)


@pytest.mark.slow
def test_circle_operator_simulation_follows_the_exact_boundary():
    from analysis.fixture_stability import fixture_stable_kd_intervals
    from analysis.spectral import loop_spectral_radius
    from models.fixtures import Circle
    from models.params import paper_design

    fixture = Circle(radius=0.02)
    design = paper_design("path", "human")  # the simulator's default operator
    design.pop("k_d")
    k_star = fixture_stable_kd_intervals(fixture, "human", **design).intervals[0][1]
    assert 0.1 < k_star < 0.3
    results = {}
    for factor in (0.8, 1.3):
        r = _run(*TASK, "--user", "human", "--k-d", f"{factor * k_star:.6f}",
                 "--initial-error", "1e-5", "--duration", "2", "--json")
        assert r.returncode == 0, r.stderr
        results[factor] = json.loads(r.stdout)
    inside, outside = results[0.8], results[1.3]
    assert inside["user"] == "human"
    assert inside["simulator"] == "models.fixtures.simulate_fixture"
    assert inside["linear_stable"] and inside["verdict"] == "settled"
    assert not outside["linear_stable"] and outside["verdict"] in ("growing", "diverged")
    # the printed radius is the linear model's at the operator the run used
    hk = paper_design("path", "human")
    p = inside["parameters"]
    assert p["human_gain"] == hk["human_gain"] and p["human_delay"] == hk["human_delay"]
    import numpy as np

    rho = float(np.max(loop_spectral_radius(fixture, "human", **p)[0]))
    assert inside["linear_spectral_radius"] == pytest.approx(rho, rel=1e-12)
    assert rho < 1.0


def test_operator_options_need_the_human_user():
    # simulate.py's main() in this process (tests/_programs.py)
    r = run_program("simulate.py", *TASK, "--user", "perfect", "--human-gain", "100")
    assert r.returncode == 2
    assert "--human-gain" in r.stderr and "--user human" in r.stderr
