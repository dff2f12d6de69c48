"""The m x m hand port of a coupled fixture (analysis.port._coupled_port).

References: the scalar path's port (a point is three decoupled copies of the
path's loop: routed through the m x m assembly on purpose, its port must be
``I_3 (x) Y_path``); an independent frequency sweep of the helix tube's
closed loop (``symbolic.fixture_mimo.fixture_mimo_arrays``, the loop model's
own assembly: the force input read off the human-gain term, the hand
velocity off the error update), and ``lambda_min(He Y)`` of that sweep at
the frequencies the exact test reports.
"""

import warnings

import numpy as np
import pytest
from scipy.linalg import expm

import analysis.coupled as coupled
from analysis.passivity import hand_port, passivity
from analysis.zwidth import couple_operator, _servo_rate_arm
from models.fixtures import Helix, Point
from models.params import paper_design
from symbolic.fixture_mimo import coefficient_model, fixture_mimo_arrays

TICK = dict(servo_delay=0.0, sensor_period=1 / 300, sensor_latency=1 / 300)


@pytest.fixture(scope="module")
def helix():
    return Helix()


@pytest.fixture
def point_as_coupled(monkeypatch):
    """A point routed through the m x m port (is_coupled forced True)."""
    real = coupled.is_coupled
    monkeypatch.setattr(coupled, "is_coupled",
                        lambda t, u="perfect": True if not isinstance(t, str) else real(t, u))
    return Point()


def _design(task, **kw):
    d = paper_design(task, "human")
    d.update(kw)
    return d


@pytest.mark.parametrize("timing", ["tick", "lifted"])
def test_point_port_is_three_copies_of_the_paths(point_as_coupled, timing):
    kw = TICK if timing == "tick" else dict(servo_delay=0.0)
    ref = hand_port("path", "human", **_design("path", **kw))
    port = hand_port(point_as_coupled, "human", **_design("path", **kw))
    N, m = ref.ticks, 3
    assert port.channels == m and port.ticks == N and port.D.shape == (m * N, m * N)
    th = np.linspace(0.01, 3.1, 9)
    Y = port.response(th).reshape(th.size, N, m, N, m)
    Yr = ref.response(th)
    scale = np.abs(Yr).max()
    for j in range(m):
        for k in range(m):
            np.testing.assert_allclose(Y[:, :, j, :, k], (j == k) * Yr, rtol=0,
                                       atol=1e-12 * scale)


def test_point_passivity_through_the_m_x_m_port_is_the_paths(point_as_coupled):
    d = _design("path", **TICK)
    ref = passivity("path", "human", kd_grid=2, **d)
    got = passivity(point_as_coupled, "human", kd_grid=2, **d)
    assert got.passive == ref.passive and got.ticks == ref.ticks
    assert got.damping_margin == pytest.approx(ref.damping_margin, rel=1e-9)
    assert got.rendered_damping == pytest.approx(ref.rendered_damping, rel=1e-9)
    assert got.rendered_stiffness == pytest.approx(ref.rendered_stiffness, rel=1e-7)
    assert got.method == ref.method == "symplectic pencil"


def _independent_response(fx, d, theta):
    """The helix's tick-rate port from its closed loop: ``f_h = -K_h e``
    (human delay 0) gives the force input ``B_f = -dA/dK_h`` on the error
    columns; the hand velocity is ``(e[k+1] - e^{T B_e} e[k]) / T``."""
    kw = {k: v for k, v in d.items() if k != "human_gain"}
    kw["human_delay"] = 0.0
    A0 = fixture_mimo_arrays(fx, "human", kind="closed", human_gain=0.0, **kw).A
    A1 = fixture_mimo_arrays(fx, "human", kind="closed", human_gain=1.0, **kw).A
    n = A0.shape[0] // 2
    e = [0, n]
    dA = A1 - A0
    assert np.abs(np.delete(dA, e, axis=1)).max() == 0.0  # only the error columns
    Bf = -dA[:, e]
    T = d["servo_period"]
    Pe = expm(T * coefficient_model(fx, "human", **dict(kw, human_gain=0.0))["Be"])
    Se = np.zeros((2, 2 * n))
    Se[0, 0] = Se[1, n] = 1.0
    Cv, Dv = (A0[e] - Pe @ Se) / T, Bf[e] / T
    eye = np.eye(2 * n)
    return np.array([Cv @ np.linalg.solve(np.exp(1j * t) * eye - A0, Bf) + Dv
                     for t in np.atleast_1d(theta)])


def test_helix_port_equals_a_direct_sweep_of_its_closed_loop(helix):
    d = _design(helix, **TICK)
    port = hand_port(helix, "human", **d)
    assert port.channels == 2 and port.ticks == 1
    th = np.linspace(1e-3, np.pi, 120)
    Yi = _independent_response(helix, d, th)
    np.testing.assert_allclose(port.response(th), Yi, rtol=0, atol=1e-11 * np.abs(Yi).max())


def test_helix_port_is_not_positive_real_and_the_margin_is_bracketed(helix):
    # the exact test (analysis.kyp on the m x m port) against the direct sweep
    from analysis import kyp

    d = _design(helix, **TICK)
    port = hand_port(helix, "human", **d)
    T = d["servo_period"]
    ct = kyp.circle_test(port.A, port.B, port.C, port.D, 0.0)
    assert not ct.holds
    Yw = _independent_response(helix, d, ct.witness)[0]
    lam = np.linalg.eigvalsh(0.5 * (Yw + Yw.conj().T))
    assert lam[0] < 0 < lam[1]  # He Y has a negative eigenvalue at the witness
    lo, hi, at = kyp.damping_margin(port.A, port.B, port.C, port.D)
    assert 0 < lo <= hi and hi - lo <= 1e-9 * hi
    # the margin binds where the frame turns: the helix's torsion times the
    # nominal speed, tau c F with tau = p / (r^2 + p^2) (a closed form)
    tau = helix.pitch / (helix.radius ** 2 + helix.pitch ** 2)
    w_turn = tau * d["c"] * d["force"]
    assert np.median(at.crossings) / T == pytest.approx(w_turn, rel=1e-5)

    def worst(b, th):
        Y = _independent_response(helix, d, th)
        Yh = np.conj(np.swapaxes(Y, 1, 2))
        return np.linalg.eigvalsh(0.5 * (Y + Yh) + b * Yh @ Y)[:, 0].min()
    th = w_turn * T * np.linspace(0.999, 1.001, 41)
    b = hi * (1 + 1e-6)
    scale = np.abs(Yw).max() + b * np.abs(Yw).max() ** 2  # of He Y + b Y^H Y
    assert worst(b, th) >= -1e-12 * scale
    assert worst(lo * (1 - 1e-3), th) < 0


@pytest.mark.slow  # the full passivity() result: its certified-damping scan, ~10 s
def test_helix_passivity_result_says_so(helix):
    d = _design(helix, **TICK)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = passivity(helix, "human", kd_grid=2, **d)
    assert not r.passive and not r.certified and r.method == "symplectic pencil"
    assert "2 x 2 port" in r.criterion["assumptions"] and r.kd_max is None
    assert r.damping_margin == r.damping_margin_bounds[1] > 0
    assert np.shape(r.response) == (r.frequency.size, 2, 2)


def test_zwidth_couples_the_same_arm_to_every_component(point_as_coupled):
    d = _design("path", **TICK)
    ref = hand_port("path", "human", **d)
    port = hand_port(point_as_coupled, "human", **d)
    arm = _servo_rate_arm(1.0, 5.0, 300.0, d["servo_period"], 1.0)
    assert couple_operator(port, *arm) == pytest.approx(couple_operator(ref, *arm),
                                                        rel=1e-12)
