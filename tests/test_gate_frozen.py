"""The gate and a curve whose linearisation varies along its reference.

Its stable set and margins are the frozen model's (NOT proved for the moving
reference, :func:`symbolic.fixture_derive.frozen_note`), so the gate fails
such a design unless its requirements accept the frozen model
(``accept_frozen_model = true``); a fixture of constant curvature (the circle)
and the paper's tasks are not affected.
"""

import pytest

from analysis.gate import Requirements, assert_margins, check_design, parse_designs


def _parabola():
    import sympy as sp

    from models.fixtures import ManifoldFixture

    s = sp.Symbol("s", real=True)
    return ManifoldFixture(sp.Matrix([s, 5 * s**2]), (s,), name="parabola",
                           guess=lambda w: w[:1])


@pytest.fixture(scope="module")
def parabola():
    return _parabola()


def test_varying_curve_fails_unless_the_frozen_model_is_accepted(parabola):
    design = dict(task=parabola, user="perfect", k_d=0.05)
    plain = check_design(design, Requirements(min_gain_margin=2.0))
    accepted = check_design(design, Requirements(min_gain_margin=2.0,
                                                 accept_frozen_model=True))
    # the frozen model's figures themselves meet the requirement (the README's
    # parabola: gain margin above 2 at k_d = 0.05) ...
    assert accepted.passed, accepted.failures
    assert accepted.gain_margin == plain.gain_margin > 2.0
    # ... but they are not proved for the moving reference
    assert not plain.passed
    assert any("NOT proved for the moving reference" in f for f in plain.failures)
    assert any("NOT proved for the moving reference" in n for n in plain.notes)
    # an explicit false is the default
    off = check_design(design, Requirements(min_gain_margin=2.0, accept_frozen_model=False))
    assert off.failures == plain.failures


def test_constant_curvature_and_paper_tasks_are_not_affected():
    circle = check_design(dict(fixture="circle", fixture_params={"radius": 0.02},
                               user="perfect", k_d=0.05), Requirements(min_gain_margin=2.0))
    assert not any("moving reference" in f for f in circle.failures)
    paper = check_design(dict(task="path", user="perfect", k_d=0.05),
                         Requirements(min_gain_margin=2.0))
    assert paper.passed and not paper.notes


@pytest.mark.parametrize("value", [1, "yes", 1.0])
def test_accept_frozen_model_must_be_a_boolean(value):
    with pytest.raises(ValueError, match="accept_frozen_model=.* must be true or false"):
        Requirements(accept_frozen_model=value)
    with pytest.raises(ValueError, match="accept_frozen_model"):
        parse_designs({"requirements": {"accept_frozen_model": value},
                       "design": [{"name": "a", "task": "path", "user": "perfect"}]})


def test_design_file_key_reaches_the_check():
    f = parse_designs({"requirements": {"min_gain_margin": 2.0},
                       "design": [{"name": "a", "task": "path", "user": "perfect",
                                   "requirements": {"accept_frozen_model": True}}]})
    assert f.designs[0].requirements.accept_frozen_model is True
    assert f.designs[0].requirements.min_gain_margin == 2.0


def test_assert_margins_takes_the_acceptance(parabola):
    design = dict(task=parabola, user="perfect", k_d=0.05)
    with pytest.raises(AssertionError, match="NOT proved for the moving reference"):
        assert_margins(design, min_gain_margin=2.0)
    assert assert_margins(design, min_gain_margin=2.0, accept_frozen_model=True).passed
