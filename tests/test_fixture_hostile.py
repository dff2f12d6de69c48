"""A user's own fixture that the analysis cannot take as it is (audit3, issue 14).

References: the user's expressions themselves (sympy at the start point:
``sqrt(s - 1)`` is imaginary and ``1/s`` infinite at ``s = 0``, the cusp
``(s^3, s^2)`` has ``r'(0) = 0``), and closed-form curvatures (the parabola
``y = a x^2``: ``2 a / (1 + 4 a^2 x^2)^(3/2)``, 10 /m at its vertex for
``a = 5``; the circle and the line: constant).
"""

import warnings

import pytest
import sympy as sp

from analysis import stable_kd_intervals
from analysis.gate import Requirements, check_design
from analysis.gate.report import format_report
from analysis.stability import StabilityWarning
from models.fixtures import Circle, Helix, Line, ManifoldFixture
from symbolic.fixture_derive import frozen_note, reference_variation

s = sp.Symbol("s", real=True)


def _curve(expr, name):
    return ManifoldFixture(sp.Matrix(expr), (s,), name=name, guess=lambda w: w[:1])


@pytest.mark.parametrize("expr, name, match", [
    ([s, sp.sqrt(s - 1)], "imaginary", "not real and finite"),   # was certified (0, 0.1917)
    ([s, 1 / s], "pole", "not real and finite"),                  # was "no stable k_d"
    ([s ** 3, s ** 2], "cusp", "loses rank"),                     # was "no stable k_d"
])
def test_reference_undefined_or_singular_at_its_start_is_refused(expr, name, match):
    fx = _curve(expr, name)
    with pytest.raises(ValueError, match=match) as info:
        stable_kd_intervals(fx, "perfect")
    assert repr(name) in str(info.value)  # names the fixture


def test_gate_refuses_an_undefined_reference_naming_design_and_key():
    fx = _curve([s, sp.sqrt(s - 1)], "imaginary")
    with pytest.raises(ValueError, match="not real and finite"):
        check_design(dict(task=fx, user="perfect", k_d=0.05))


def test_varying_curvature_is_said_not_proved_for_the_moving_reference(capsys):
    para = _curve([s, 5 * s ** 2], "parabola")
    v = reference_variation(para)
    assert v["varies"] and v["curvature"][1] == pytest.approx(10.0, rel=1e-12)
    x = 0.05 / 1.0  # the window's end: 5 cm of arc from the vertex, |r'(0)| = 1
    assert v["curvature"][0] == pytest.approx(10.0 / (1 + 100 * x * x) ** 1.5, rel=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        st = stable_kd_intervals(para, "perfect")
    assert st.note.startswith("NOT proved for the moving reference")
    assert "NOT proved for the moving reference" in st.to_dict()["note"]
    c = check_design(dict(task=para, user="perfect", k_d=0.05),
                     Requirements(2.0, None, None))
    assert any(n.startswith("NOT proved for the moving reference") for n in c.notes)
    assert "NOTE: NOT proved for the moving reference" in format_report([c])


@pytest.mark.parametrize("fx", [Line(), Circle(radius=0.02), Helix()])
def test_constant_linearisations_carry_no_frozen_note(fx):
    assert frozen_note(fx) == ""


def test_fixture_kd_names_a_coupled_loop_and_the_frozen_model():
    # the tube's line said "m = 2 decoupled copies" (its loop is coupled)
    from tests._programs import run_program

    r = run_program("fixture_kd.py", "--task", "tube")
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0]
    assert "a coupled 2 x 2 loop" in first and "decoupled" not in first


def test_monte_carlo_of_a_varying_curve_says_the_frozen_model():
    # the method text of analysis.monte_carlo_human ends with this caveat (the
    # population run itself needs the human derivation: seconds of sympy)
    from analysis.monte_carlo import _frozen

    assert _frozen(_curve([s, 5 * s ** 2], "parabola")).startswith(
        "; NOT proved for the moving reference")
    assert _frozen("path") == "" and _frozen(Circle()) == ""


def test_error_of_the_wrong_dimension_is_refused_naming_the_attribute():
    # a planar curve has one error component; m = 2 claimed (was
    # "Matrix size mismatch: (2, 1) * (2, 1)" from sympy)
    fx = _curve([s, s], "wrongm")
    fx.m = 2
    with pytest.raises(ValueError, match=r"N_expr has shape \(6, 1\); allowed: \(6, 2\)"):
        stable_kd_intervals(fx, "perfect")
