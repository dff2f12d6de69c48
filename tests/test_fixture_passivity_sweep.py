"""Fixtures in passivity, zwidth and simulate_sweep (issue 14).

References: the paper's own hand ports (a line is the path, a cone fixture
the paper's cone: the port of one decoupled copy, to 1e-12); the circle's
hand port against the closed-loop eigenvalues of its own linear model with
the hand free (``K_h = 0``; an identity of tests/test_passivity.py, here on
a fixture whose frame turns); the swept simulator against direct
simulate_fixture runs (bitwise) and against the exact linear k_d set.
"""

import numpy as np
import pytest

import symbolic
from analysis import simulate_sweep
from analysis.passivity import hand_port, passivity
from analysis.sweep import SerialExecutor
from models.fixtures import Circle, Cone, Line, Point
from models.params import paper_design


@pytest.mark.parametrize("fixture, paper", [(Line(), "path"), (Point(), "path"),
                                            (Cone(), "rcm")])
def test_hand_port_of_a_decoupled_fixture_is_the_papers(fixture, paper):
    kw = dict(paper_design(paper, "human"), k_d=0.05)
    a, b = hand_port(fixture, "human", **kw), hand_port(paper, "human", **kw)
    for name in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12,
                                   atol=1e-14)
    pa, pb = passivity(fixture, "human", kd_grid=2, **kw), passivity(paper, "human",
                                                                     kd_grid=2, **kw)
    assert pa.passive == pb.passive and pa.certified == pb.certified
    assert pa.damping_margin == pytest.approx(pb.damping_margin, rel=1e-9)
    assert pa.units == pb.units


def test_circle_port_poles_are_its_linear_model():
    c = Circle(radius=0.02)
    kw = dict(paper_design("path", "human"), human_gain=0.0, human_delay=0.0, k_d=0.2)
    pa = symbolic.plant_arrays(c, "human", **kw)
    port = hand_port(c, "human", **kw)
    e1 = np.linalg.eigvals(pa.A)
    e2 = np.linalg.eigvals(port.A)
    e1, e2 = e1[np.abs(e1) > 1e-9], e2[np.abs(e2) > 1e-9]
    np.testing.assert_allclose(np.sort(np.abs(e1)), np.sort(np.abs(e2)), rtol=1e-9)
    # the turning frame enters: the circle's port differs from the line's
    line = hand_port(Line(), "human", **kw)
    assert np.max(np.abs(port.A - line.A)) > 1e-8


@pytest.mark.slow
def test_coupled_fixture_hand_port_is_its_m_x_m_port():
    # ~10 s with an empty derivation cache: the tube's human derivation; the
    # m x m port itself is checked in tests/test_coupled_port.py
    port = hand_port("tube", "human", **dict(paper_design("path", "human"), k_d=0.05))
    assert port.channels == 2 and port.D.shape == (2 * port.ticks, 2 * port.ticks)


def test_simulate_sweep_of_a_fixture():
    from analysis import stable_kd_intervals
    from models.fixtures import simulate_fixture

    # a straight line: no steady offset (a curved reference's offset counts
    # in the norm's growth from a small initial error)
    c = Line()
    kd_star = stable_kd_intervals(c, "perfect").intervals[0][1]  # 0.191743
    kds = np.array([0.8, 1.3]) * kd_star
    out = simulate_sweep(c, "perfect", k_d=kds, initial_error=1e-6, duration=3.0,
                         executor=SerialExecutor(), chunk=1)
    assert out["growth"].shape == (2,)
    assert out["growth"][0] < 1.0 < out["growth"][1]  # decays inside, grows outside
    # each member is the direct run's
    r = simulate_fixture(c, duration=3.0, k_d=float(kds[0]), initial_error=[1e-6])
    assert out["max_error"][0] == np.max(np.abs(r.error))
    assert out["final_error"][0] == abs(r.error[-1, 0])
    with pytest.raises(TypeError, match="seed is not accepted with a fixture"):
        simulate_sweep(c, "perfect", k_d=kds, seed=1, duration=1.0)


def test_zwidth_of_a_line_is_the_paths():
    from analysis.zwidth import z_width_map

    grid = dict(k_d=0.08, arm_stiffness=(100.0, 1000.0, 4), arm_mass=(0.5, 3.0, 4))
    a = z_width_map(Line(), "human", **grid).to_dict()
    b = z_width_map("path", "human", **grid).to_dict()
    assert a.pop("task") != b.pop("task")
    assert a == b
