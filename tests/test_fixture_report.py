"""symbolic.report.derivation(fixture): the readable derivation of any fixture.

The numbers in the text are checked against the functions that compute them
independently of the report (fixture_stable_kd_intervals, the paper's
straight-path analysis, fixture_rotation_factor); DERIVATION.md (the
paper's two tasks) is checked by tests/test_symbolic_report.py, unchanged.
"""

import re

import numpy as np
import pytest
import sympy as sp

from models.fixtures import Circle, Point, Tube
from symbolic.report import derivation


@pytest.mark.slow
def test_point_derivation_numbers_match_the_analysis():
    from analysis import stable_kd_intervals

    text = derivation(Point())
    assert text.startswith("# Derivation of the fixture loop: point (perfect user)")
    assert "**Decoupled**" in text and "3 copies" in text
    ref = stable_kd_intervals("path", "perfect")  # the paper's straight path: 0.191743
    got = re.search(r"Stable \$k_d\$ set: \(([0-9.]+), ([0-9.]+)\)", text)
    assert float(got.group(2)) == pytest.approx(ref.intervals[0][1], abs=1e-9)
    assert "certified." in text and "UNSTABLE" not in text


@pytest.mark.slow
def test_unstable_design_says_so():
    text = derivation(Point(), k_d=0.5)  # outside (0, 0.1917)
    assert "(**UNSTABLE**)" in text


def test_circle_kappa_in_the_text():
    from models.params import paper_design
    from symbolic.fixture_derive import fixture_rotation_factor

    text = derivation(Circle(radius=0.02), "human", numbers=False)
    kw = paper_design("path", "human")
    f = fixture_rotation_factor(Circle(radius=0.02), "human", "m")
    k1 = float(f(kw["c"], kw["c_tau"], kw["k_d"], kw["force"], kw["error_scale"],
                 kw["human_gain"], kw["servo_period"], 1))
    got = float(re.search(r"kappa\(1\) = ([0-9.]+)", text).group(1))
    assert got == pytest.approx(k1, abs=1e-10)
    assert "Stable $k_d$ set" not in text  # numbers=False


def test_bad_arguments():
    with pytest.raises(TypeError, match="banana"):
        derivation(Point(), banana=1.0)
    with pytest.raises(ValueError, match="user='robot'"):
        derivation(Point(), "robot")


@pytest.mark.slow
def test_helix_tube_is_reported_coupled():
    s = sp.Symbol("s")
    tube = Tube([5e-5 * sp.cos(s), 5e-5 * sp.sin(s), 0.002 * s], s, (0.0, 20.0),
                axis=(0.0, 0.0, 1.0))
    text = derivation(tube)
    assert "**Coupled**" in text and r"\bar B_m(10)" in text
    assert "multiloop disk margin" in text
    hi = float(re.search(r"Stable \$k_d\$ set: \(([0-9.]+), ([0-9.]+)\)", text).group(2))
    assert 0.185 < hi < 0.195  # 0.191079 (tests/test_mimo.py)
    assert np.isfinite(hi)
