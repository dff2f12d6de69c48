"""A fixture defined in a user's own module (a file written here, outside
vfstab) through the command lines, the margin gate and the simulator
(issue 14, Done when), and the built-ins with parameters and units in the
printouts.

References: the parabola's loop at its vertex is the straight line's (the
frozen model), whose exact boundary is the root of the frame polynomial
``z^3 - z^2 + T a (9 z + 1)`` of the path design (tests/test_fixture_downstream.py,
numpy roots and brentq); its gain margin at ``k_d`` is ``g*/g``; the
gate's verdicts follow from those margins against the file's requirements.
"""

import json
import os
import textwrap

import pytest

from _programs import program, run_program
from test_fixture_downstream import KD_LINE

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

MODULE = textwrap.dedent('''
    """A user's fixture: y = a x^2, written as sympy expressions."""
    import sympy as sp

    from models.fixtures import ManifoldFixture

    s = sp.Symbol("s", real=True)


    def _guess(w):
        return w[:1]


    class Parabola(ManifoldFixture):
        def __init__(self, a=5.0):
            super().__init__(sp.Matrix([s, a * s**2]), (s,), name="parabola",
                             guess=_guess)
    ''')


@pytest.fixture
def user_dir(tmp_path):
    (tmp_path / "my_fixture.py").write_text(MODULE)
    return tmp_path


def _run(script, *args, cwd, pythonpath=(), process=False):
    """The program run from ``cwd``: in a new interpreter (``process=True``:
    the module search of a new process from its working folder or its
    PYTHONPATH, what a user runs) or its ``main(argv)`` in this process
    (tests/_programs.py)."""
    return run_program(script, *args, cwd=cwd, pythonpath=pythonpath, process=process)


def _g(k):
    return k / (1.0 - k)


@pytest.mark.slow
def test_user_module_fixture_through_the_command_lines(user_dir):
    # new interpreters: the file found from the working folder (stable_kd.py)
    # and the dotted module from PYTHONPATH (margins.py); the other programs
    # run their main() in this process from the same folder (each also has a
    # subprocess test in its own test file)
    task = ("--task", "my_fixture.py:Parabola", "--fixture-param", "a=3")
    r = _run("stable_kd.py", *task, "--user", "perfect", "--json", cwd=user_dir,
             process=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["task"]["fixture"] == "parabola" and out["task"]["units"]["force"] == "N"
    assert out["intervals"][0][1] == pytest.approx(KD_LINE, abs=1e-9)
    # a dotted module on the Python path, the same fixture
    r = _run("margins.py", "--task", "my_fixture:Parabola", "--user", "perfect",
             "--k-d", "0.05", "--json", cwd=ROOT, pythonpath=(str(user_dir),), process=True)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert m["verdict"] == "stable"
    assert m["gain_margin"] == pytest.approx(_g(KD_LINE) / _g(0.05), rel=1e-8)
    r = _run("root_locus.py", *task, "--user", "perfect", "--n", "20", "--out",
             str(user_dir / "rl.png"), "--json", cwd=user_dir)
    assert r.returncode == 0, r.stderr
    crossings = [k for k, _ in json.loads(r.stdout)["crossings"]]
    assert crossings == [pytest.approx(KD_LINE, abs=1e-9)]
    r = _run("gain_map.py", *task, "--user", "perfect", "--x", "force", "1", "4", "4",
             "--y", "k_d", "0", "0.3", "4", "--out", str(user_dir / "maps"), "--json",
             cwd=user_dir)
    assert r.returncode == 0, r.stderr
    gm = json.loads(r.stdout)
    assert gm["task"] == "fixture parabola"
    at_2n = [b["pieces"] for b in gm["boundary"] if b["x"] == 2.0][0]
    assert at_2n[0][1] == pytest.approx(KD_LINE, abs=1e-9)
    assert (user_dir / "maps" / "gain_map_fixture_parabola_perfect.png").exists()
    # the generic nonlinear simulator: decays inside the set, grows outside
    inside = _run("simulate.py", *task, "--user", "perfect", "--k-d", "0.05",
                  "--initial-error", "1e-4", "--duration", "1", "--json", cwd=user_dir)
    assert inside.returncode == 0, inside.stderr
    s_in = json.loads(inside.stdout)
    assert s_in["simulator"] == "models.fixtures.simulate_fixture"
    assert s_in["verdict"] == "settled" and abs(s_in["error_end"][0]) < 0.1e-4
    outside = _run("simulate.py", *task, "--user", "perfect", "--k-d",
                   f"{1.2 * KD_LINE:.6f}", "--initial-error", "1e-7", "--duration", "2",
                   "--json", cwd=user_dir)
    s_out = json.loads(outside.stdout)
    assert s_out["verdict"] in ("growing", "diverged") and not s_out["linear_stable"]
    assert "UNSTABLE" in outside.stderr
    # the simulator validation of the exact boundary: decays at 0.9 k*, grows at 1.1 k*
    r = _run("fixture_kd.py", *task, "--validate", "--json", cwd=user_dir)
    assert r.returncode == 0, r.stderr
    v = json.loads(r.stdout)["validation"]
    assert v["boundary"] == pytest.approx(KD_LINE, abs=1e-9)
    assert v["ratio_inside"] < 1.0 < v["ratio_outside"] and v["agrees"]


@pytest.mark.slow
def test_user_module_fixture_through_the_gate(user_dir):
    (user_dir / "designs.toml").write_text(textwrap.dedent('''
        [requirements]
        min_gain_margin = 2.0

        [[design]]
        name = "parabola inside"
        fixture = "my_fixture.py:Parabola"
        fixture_params = { a = 3.0 }
        requirements = { accept_frozen_model = true }
        user = "perfect"
        k_d = 0.05

        [[design]]
        name = "circle"
        fixture = "circle"
        user = "perfect"
        k_d = 0.05
        [design.fixture_params]
        radius = 0.02
        '''))
    # from another folder: the module is found beside the design file (a new
    # interpreter; the reruns below call check_margins.py's main() here)
    r = _run("check_margins.py", str(user_dir / "designs.toml"), "--json", cwd=ROOT,
             process=True)
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout)
    gm = {d["name"]: d["gain_margin"] for d in out["designs"]}
    assert gm["parabola inside"] == pytest.approx(_g(KD_LINE) / _g(0.05), rel=1e-8)
    # k_d 0.12: g*/g = 1.74 < 2, evaluated and failed (exit 1)
    text = (user_dir / "designs.toml").read_text().replace("k_d = 0.05\n\n[[design]]",
                                                            "k_d = 0.12\n\n[[design]]", 1)
    (user_dir / "designs.toml").write_text(text)
    r = _run("check_margins.py", str(user_dir / "designs.toml"), cwd=ROOT)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "parabola inside: FAIL: gain margin" in r.stdout
    assert _g(KD_LINE) / _g(0.12) < 2.0
    # without accepting the frozen model the varying curve fails (exit 1): its
    # figures are not proved for the moving reference
    (user_dir / "frozen.toml").write_text(
        text.replace("requirements = { accept_frozen_model = true }\n", "", 1)
            .replace("k_d = 0.12", "k_d = 0.05", 1))
    r = _run("check_margins.py", str(user_dir / "frozen.toml"), cwd=ROOT)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "parabola inside: FAIL: stability NOT proved for the moving reference" \
        in r.stdout, r.stdout
    # a module that is not there, a bad parameter: exit 2 naming the key
    for old, new, key in (("my_fixture.py:Parabola", "nothere.py:Parabola", "fixture"),
                          ("radius = 0.02", "radius = -1.0", "fixture")):
        (user_dir / "bad.toml").write_text(text.replace(old, new))
        r = _run("check_margins.py", str(user_dir / "bad.toml"), cwd=ROOT)
        assert r.returncode == 2 and f"key '{key}'" in r.stderr, r.stderr


def test_builtin_fixture_options_and_units_in_process(capsys):
    stable_kd = program("stable_kd.py")
    assert stable_kd.main(["--task", "cone", "--user", "perfect"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("fixture rcm/perfect: stable k_d pieces")
    assert "rotation, error in rad, force in N m, human_gain in N m/rad" in text
    assert stable_kd.main(["--task", "point", "--user", "perfect"]) == 0
    text = capsys.readouterr().out
    assert "force in N," in text and "3 decoupled copies" in text
    for argv, words in (
            (["--task", "banana", "--user", "perfect"], "--task: task='banana'"),
            (["--task", "circle", "--fixture-param", "radius=-1", "--user", "perfect"],
             "--task: radius=-1"),
            (["--task", "circle", "--fixture-param", "radius", "--user", "perfect"],
             "--fixture-param 'radius' must be KEY=VALUE"),
            (["--task", "path", "--fixture-param", "radius=1", "--user", "perfect"],
             "takes no parameters"),
            (["--task", "circle", "--user", "perfect", "--velocity-bandwidth-hz", "5"],
             "--velocity-bandwidth-hz: velocity_bandwidth_hz=5.0 is not available")):
        with pytest.raises(SystemExit) as exc:
            stable_kd.main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and words in err and err.count("\n") == 1, err
