"""Tests of the margin gate: analysis/gate/, scripts/check_margins.py,
designs/paper.toml.

References: closed forms of the canonical model.  The cone, perfect user,
one servo tick: ``z^2 - z + T a kappa(1)``, stable for ``T a kappa(1) < 1``,
so the paper's ``k_d = 0.5`` (``g = 1``, ``T a = 1/300``) has a gain margin
of exactly ``300 / kappa(1)`` (300.0039), with the rotating error frame's
``kappa(A) = (sin((A + 1) alpha) - sin(A alpha)) / alpha``,
``alpha = c F T`` (hand derivation in tests/test_symbolic_rotating_frame.py).
The path, perfect user, 30 Hz camera with one frame of latency and one servo
tick: ``z^3 - z^2 + 9 T a z + T a`` (the lifted model); the Jury conditions
reduce to ``T a < sqrt(26) - 5``, so the gain margin at ``k_d`` is
``(sqrt(26) - 5) / (T c (1 - c_tau) F s g)``.
"""

import json
import math
import os
import textwrap

import pytest

from analysis.gate import (
    DESIGN_KEYS,
    DesignFileError,
    Requirements,
    assert_margins,
    check_design,
    format_report,
    load_designs,
    make_design,
)
from models.params import PIXELS_PER_METRE, SERVO_PERIOD

from _programs import program

ROOT = os.path.join(os.path.dirname(__file__), os.pardir)
PAPER_TOML = os.path.join(ROOT, "designs", "paper.toml")


def _path_perfect_gm(k_d):
    # Jury: T a < sqrt(26) - 5 for z^3 - z^2 + 9 T a z + T a
    g = k_d / (1 - k_d)
    Ta = SERVO_PERIOD * 0.004 * 0.7 * 2.0 * PIXELS_PER_METRE * g
    return (math.sqrt(26) - 5) / Ta


def _write(tmp_path, text, name="d.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return str(p)


# ------------------------------------------------------ the paper's designs
@pytest.fixture(scope="module")
def paper_run():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = program("check_margins.py").main([PAPER_TOML, "--json"])
    return rc, json.loads(buf.getvalue())


def test_paper_designs_pass_their_stated_margins(paper_run):
    rc, obj = paper_run
    assert rc == 0 and obj["passed"]
    names = [d["name"] for d in obj["designs"]]
    assert names == ["rcm, autonomous (paper k_d 0.5)", "rcm, cooperative (paper k_d 0.08)",
                     "path, cooperative (paper k_d 0.08)", "path, autonomous (k_d 0.08)"]
    assert all(d["stable"] and d["passed"] for d in obj["designs"])


def test_paper_margins_match_closed_forms(paper_run):
    _, obj = paper_run
    by = {d["name"]: d for d in obj["designs"]}
    # cone: T a kappa(1) < 1 with T a = g / 300 -> factor 300 / kappa(1) on g = 1
    alpha = 5.0 * 0.2 * SERVO_PERIOD
    kappa1 = (math.sin(2 * alpha) - math.sin(alpha)) / alpha
    assert by["rcm, autonomous (paper k_d 0.5)"]["gain_margin"] == pytest.approx(
        300 / kappa1, rel=1e-9)
    assert by["path, autonomous (k_d 0.08)"]["gain_margin"] == pytest.approx(
        _path_perfect_gm(0.08), rel=1e-9)


def test_paper_toml_requirements_are_the_stated_ones():
    f = load_designs(PAPER_TOML)
    assert f.requirements == Requirements(2.0, 45.0, 0.05)
    # per-design override of the cone design, the others inherit
    assert f.designs[0].requirements == Requirements(100.0, 45.0, 0.05)
    assert all(d.requirements == f.requirements for d in f.designs[1:])


def test_over_gained_copy_fails(tmp_path, capsys):
    # the paper file with the cooperative path gain raised from 0.08 to 0.5
    old = 'user = "human"\nk_d = 0.08\n\n[[design]]\nname = "path, autonomous'
    text = open(PAPER_TOML).read()
    assert text.count(old) == 1
    path = _write(tmp_path, text.replace(old, old.replace("0.08", "0.5", 1)))
    # the whole copy is validated; the changed design and a neighbour are
    # checked (the cone designs were checked by paper_run and did not change)
    rc = program("check_margins.py").main([path, "--design", "path, cooperative (paper k_d 0.08)",
                         "--design", "path, autonomous (k_d 0.08)"])
    out = capsys.readouterr().out
    assert rc == 1
    assert "path, cooperative (paper k_d 0.08): FAIL: unstable" in out
    assert "1 of 2 designs pass" in out


def test_design_filter_rejects_unknown_names(capsys):
    with pytest.raises(SystemExit) as exc:
        program("check_margins.py").main([PAPER_TOML, "--design", "nope"])
    assert exc.value.code == 2
    assert "--design: 'nope' is not a design" in capsys.readouterr().err


def test_stable_design_failing_a_margin(tmp_path, capsys):
    # k_d = 0.15 on the autonomous path: stable (k_d < 0.1917) but the gain
    # margin is (sqrt 26 - 5)/T a = 1.34 < 2
    gm = _path_perfect_gm(0.15)
    assert 1 < gm < 2
    path = _write(tmp_path, """
        [requirements]
        min_gain_margin = 2.0
        [[design]]
        name = "hot"
        task = "path"
        user = "perfect"
        k_d = 0.15
        [[design]]
        name = "cool"
        task = "path"
        user = "perfect"
        k_d = 0.05
        """)
    rc = program("check_margins.py").main([path])
    out = capsys.readouterr().out
    assert rc == 1
    assert f"hot: FAIL: gain margin {gm:.3g} < 2" in out
    assert "cool:" not in out and "1 of 2 designs pass" in out


def test_per_design_requirements_override(tmp_path):
    path = _write(tmp_path, """
        [requirements]
        min_gain_margin = 2.0
        min_phase_margin_deg = 30.0
        [[design]]
        name = "hot"
        task = "path"
        user = "perfect"
        k_d = 0.15
          [design.requirements]
          min_gain_margin = 1.2
          min_phase_margin_deg = 10.0
        """)
    (d,) = load_designs(path).designs
    assert d.requirements == Requirements(1.2, 10.0, None)
    assert check_design(d).passed


# ------------------------------------------------------------ invalid files
@pytest.mark.parametrize("body,needle", [
    ("[[design]]\nname = 'a'\ntask = 'path'\nuser = 'human'\nkd = 0.1\n",
     "design 'a': unknown key 'kd'"),
    ("[[design]]\nname = 'a'\ntask = 'path'\nuser = 'human'\nk_d = 1.2\n",
     "design 'a': key 'k_d': k_d=1.2 is outside [0, 1)"),
    ("[[design]]\nname = 'a'\ntask = 'path'\nuser = 'human'\nc_tau = -0.1\n",
     "design 'a': key 'c_tau'"),
    ("[[design]]\nname = 'a'\ntask = 'path'\nuser = 'human'\nforce = '2'\n",
     "design 'a': key 'force': force='2' must be a number"),
    ("[[design]]\nname = 'a'\ntask = 'path'\nuser = 'human'\nservo_delay = 0.001\n",
     "design 'a': key 'servo_delay'"),
    ("[[design]]\nname = 'a'\ntask = 'cone'\nuser = 'human'\n",
     "design 'a': key 'task'"),
    ("[[design]]\nname = 'a'\ntask = 'rcm'\nuser = 'perfect'\nhuman_gain = 1.0\n",
     "design 'a': key 'human_gain'"),
    ("[[design]]\nname = 'a'\ntask = 'rcm'\n", "design 'a': key 'user'"),
    ("[[design]]\ntask = 'rcm'\nuser = 'human'\n", "design #1: key 'name' is missing"),
    ("[[design]]\nname = 'a'\ntask = 'rcm'\nuser = 'human'\n"
     "[[design]]\nname = 'a'\ntask = 'rcm'\nuser = 'human'\n", "duplicate design name"),
    ("[requirements]\nmin_phase_margin_deg = 200\n[[design]]\nname = 'a'\n"
     "task = 'rcm'\nuser = 'human'\n", "min_phase_margin_deg=200 is outside [0, 180]"),
    ("[requirements]\nmin_gain = 2\n[[design]]\nname = 'a'\ntask = 'rcm'\nuser = 'human'\n",
     "unknown key 'min_gain'"),
    ("[[design]]\nname = 'a'\ntask = 'rcm'\nuser = 'human'\n[design.requirements]\n"
     "min_delay_margin_s = 'x'\n", "design 'a': [design.requirements]"),
    ("[requirements]\nmin_gain_margin = 2\n", "no [[design]] table"),
    ("[[designs]]\nname = 'a'\n", "unknown top-level key 'designs'"),
    ("[[design]\nname = 'a'\n", "invalid TOML"),
])
def test_invalid_files_exit_2_naming_design_and_key(tmp_path, capsys, body, needle):
    path = _write(tmp_path, body)
    with pytest.raises(SystemExit) as exc:
        program("check_margins.py").main([path])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert needle in err, err
    with pytest.raises(DesignFileError, match=None):
        load_designs(path)


def test_missing_file_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        program("check_margins.py").main([str(tmp_path / "nope.toml")])
    assert exc.value.code == 2
    assert "nope.toml: no such file" in capsys.readouterr().err


# ------------------------------------------------------------ assert helper
def test_assert_margins_passes_and_returns_the_check():
    check = assert_margins({"task": "path", "user": "perfect", "k_d": 0.08},
                           min_gain_margin=2.5)
    assert check.passed
    assert check.gain_margin == pytest.approx(_path_perfect_gm(0.08), rel=1e-9)


def test_assert_margins_raises_with_the_report():
    design = make_design({"task": "path", "user": "perfect", "k_d": 0.08}, name="mine")
    with pytest.raises(AssertionError) as exc:
        assert_margins(design, min_gain_margin=3.0)
    text = str(exc.value)
    reqs = Requirements(min_gain_margin=3.0)
    assert text == format_report([check_design(design, reqs)])
    assert "mine: FAIL: gain margin 2.73 < 3" in text


def test_assert_margins_bad_input():
    with pytest.raises(TypeError, match="'kd'"):
        assert_margins({"task": "path", "user": "perfect", "kd": 0.1})
    with pytest.raises(ValueError, match="min_gain_margin=0.5"):
        assert_margins({"task": "path", "user": "perfect"}, min_gain_margin=0.5)
    with pytest.raises(ValueError, match="task is required"):
        make_design({"user": "perfect"})
    # issue 11: assert_margins(3) said "'int' object is not iterable"
    for bad in (3, "path", None, [("task", "path")]):
        with pytest.raises(TypeError, match=r"design=.* must be a Design or a mapping"):
            assert_margins(bad)


def test_design_keys_are_the_canonical_keywords():
    from analysis.stability import MODEL_KEYWORDS

    # task or a fixture (with its parameters), user, and the model keywords
    assert set(DESIGN_KEYS) == {"task", "fixture", "fixture_params", "user"} | \
        set(MODEL_KEYWORDS)


def test_designs_with_the_operator_arm(tmp_path):
    # reference: analysis.margins with the same keywords; the cone with the
    # van Beek arm has no stable k_d (test_plants), so its gate fails
    from analysis import margins

    arm = {"arm_mass": 0.554, "arm_damping": 6.45, "arm_stiffness": 135.0}
    check = assert_margins({"task": "path", "user": "human", "k_d": 0.08, **arm},
                           min_gain_margin=2.0)
    ref = margins("path", "human", k_d=0.08, python_control=False, **arm)
    assert check.passed and check.gain_margin == pytest.approx(ref.gain_margin, rel=1e-12)
    assert check.gain_margin != pytest.approx(
        margins("path", "human", k_d=0.08, python_control=False).gain_margin, rel=1e-6)
    with pytest.raises(AssertionError, match="unstable"):
        assert_margins({"task": "rcm", "user": "human", "k_d": 0.08, **arm},
                       min_gain_margin=2.0)
    with pytest.raises(ValueError, match="arm_mass"):
        make_design({"task": "path", "user": "human", "arm_mass": -1.0})


def test_unstable_design_reports_its_spectral_radius(tmp_path, capsys):
    """Regression (issue 10): an unstable design said only 'unstable'; the
    autonomous path at the paper's cone gain 0.5 has spectral radius 1.9687
    (roots of z^3 - z^2 + 9 T a z + T a, closed form above)."""
    import numpy as np

    g = 1.0  # k_d = 0.5
    Ta = SERVO_PERIOD * 0.004 * 0.7 * 2.0 * PIXELS_PER_METRE * g
    rho = max(abs(np.roots([1, -1, 9 * Ta, Ta])))
    c = check_design({"task": "path", "user": "perfect", "k_d": 0.5})
    assert not c.passed and c.spectral_radius == pytest.approx(rho, rel=1e-9)
    assert c.failures[0] == f"unstable: spectral radius {rho:.4g} at k_d = 0.5"
    path = _write(tmp_path, """
        [[design]]
        name = "bad"
        task = "path"
        user = "perfect"
        k_d = 0.5
        """)
    assert program("check_margins.py").main([path]) == 1
    out = capsys.readouterr().out
    assert f"NO (rho {rho:.4g})" in out and "FAIL: unstable: spectral radius" in out
    assert program("check_margins.py").main([path, "--json"]) == 1
    d = json.loads(capsys.readouterr().out)["designs"][0]
    assert d["stable"] is False and d["spectral_radius"] == pytest.approx(rho, rel=1e-9)
    # the default design of the file's task/user (k_d 0.055) passes
    assert check_design({"task": "path", "user": "perfect"}).passed
