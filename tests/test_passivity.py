"""analysis.passivity: the hand port against closed forms, the linear model
and random passive operators coupled to it (closed-loop eigenvalues)."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from _programs import run_program
from numpy.polynomial import polynomial as P

import symbolic
from analysis.passivity import hand_port, passivity, port_response
from analysis.zwidth import couple_operator

T = 1 / 300
C, CT, F, S = 0.004, 0.3, 2.0, 22360.68
BASE = dict(c=C, c_tau=CT, force=F, servo_period=T, error_scale=S)
TICK = dict(BASE, servo_delay=0.0, sensor_period=T, sensor_latency=0.0)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _a(kd):
    return C * (1 - CT) * F * S * kd / (1 - kd)


# ------------------------------------------------------------ helpers (tests)
def _tustin(terms):
    """Z(z) (num, den; highest first) of a sum of PR impedances in s
    (mass m s, damper b, spring k/s, spring-damper lag k b/(b s + k)),
    discretised by Tustin (which maps positive real to positive real)."""
    n, d = np.array([0.0]), np.array([1.0])
    for kind, p in terms:
        if kind == "m":
            tn, td = [0.0, p], [1.0]
        elif kind == "b":
            tn, td = [p], [1.0]
        elif kind == "k":
            tn, td = [p], [0.0, 1.0]
        else:
            tn, td = [p[0] * p[1]], [p[0], p[1]]
        n, d = P.polyadd(P.polymul(n, td), P.polymul(tn, d)), P.polymul(d, td)
    m = max(len(n), len(d)) - 1

    def sub(cf):
        out = np.array([0.0])
        for i, ci in enumerate(cf):
            out = P.polyadd(out, ci * (2 / T) ** i * P.polymul(
                P.polypow([-1, 1], i), P.polypow([1, 1], m - i)))
        return out
    return sub(n)[::-1], sub(d)[::-1]


def _coupled_radius(port, terms):
    """Spectral radius of the port with f = -Z(q) y (the operator lifted;
    analysis.zwidth.couple_operator)."""
    return couple_operator(port, *_tustin(terms))


def _random_terms(rng):
    out = []
    for k in rng.choice(["m", "b", "k", "lag"], size=rng.integers(1, 4), replace=False):
        if k == "m":
            out.append(("m", 10 ** rng.uniform(-2, 1.5)))
        elif k == "b":
            out.append(("b", 10 ** rng.uniform(-1, 3)))
        elif k == "k":
            out.append(("k", 10 ** rng.uniform(0, 5)))
        else:
            out.append(("lag", (10 ** rng.uniform(0, 5), 10 ** rng.uniform(-1, 3))))
    return out


# ------------------------------------------------------------ closed forms
def test_tick_port_closed_form():
    """d = 0, N = 1, path: e[k+1] = e[k] + T (beta_h f - a e), y = beta_h f - a e,
    so Y(z) = beta_h (z - 1)/(z - 1 + a T) (by hand); Re Y = beta_h (1 - cos)
    (2 - a T)/|.|^2: passive iff a T < 2, Re(1/Y) = (1 - a T/2)/beta_h."""
    kd = 0.3
    a, bh = _a(kd), C * CT
    port = hand_port("path", "human", k_d=kd, **TICK)
    th = np.array([0.01, 0.5, 2.0, 3.1])
    z = np.exp(1j * th)
    np.testing.assert_allclose(port.response(th)[:, 0, 0], bh * (z - 1) / (z - 1 + a * T),
                               rtol=1e-12)
    r = passivity("path", "human", k_d=kd, kd_grid=2, **TICK)
    assert r.passive and r.certified
    # the margin is proved at the upper end of a bracket (analysis.kyp); in
    # this degenerate case (Phi_b = (b - b*) |W|^2) the bracket is 1e-9 wide
    np.testing.assert_allclose(r.damping_margin, -(1 - a * T / 2) / bh, rtol=2e-9)
    lo, hi = r.damping_margin_bounds
    assert lo <= -(1 - a * T / 2) / bh * (1 - 1e-12) and hi >= -(1 - a * T / 2) / bh * (1 + 1e-12)
    np.testing.assert_allclose(r.rendered_damping, (1 - a * T / 2) / bh, rtol=1e-9)
    np.testing.assert_allclose(r.rendered_stiffness, a / bh, rtol=1e-6)


def test_tick_port_kd_max_closed_form():
    """a T = 2 at g = 2 / (T c (1 - c_tau) F s): k_d = g / (1 + g)."""
    g = 2 / (T * C * (1 - CT) * F * S)
    r = passivity("path", "human", k_d=0.1, kd_grid=20, **TICK)
    assert r.kd_max == pytest.approx(g / (1 + g), abs=1e-7)


def test_delayed_admittance_closed_form():
    """Along D: y = c f[k - 1].  Re(1/Y) = cos(theta)/c, so the circle
    condition needs b >= 1/c; but the port with a damper b > 1/c is unstable
    (v[k] = -b c v[k-1]): no damping certifies it."""
    r = passivity("path", "human", direction="preferred")
    assert r.damping_margin == pytest.approx(1 / C, rel=1e-6)
    assert not r.passive and not r.certified and r.certified_damping is None
    assert r.kd_max is None
    port = hand_port("path", "human", direction="preferred", k_d=0.08,
                     **dict(BASE, servo_delay=T))
    Ab = port.with_damper(1.01 / C)[0]
    assert np.max(np.abs(np.linalg.eigvals(Ab))) == pytest.approx(1.01, rel=1e-9)
    r2 = passivity("path", "human", direction="preferred", operator_damping=1.01 / C)
    assert not r2.certified  # the circle condition alone would say yes
    r0 = passivity("path", "human", direction="preferred", servo_delay=0.0)
    assert r0.passive and r0.damping_margin == pytest.approx(-1 / C, rel=1e-9)


def test_paper_designs_not_certified():
    """The paper's designs have a one-tick servo delay: no feedthrough, so
    not positive real for any operator damping (proved in the result)."""
    for task in ("path", "rcm"):
        r = passivity(task, "human")
        assert not r.passive and r.certified_damping is None and r.kd_max is None
        assert "no feedthrough" in r.reason


def test_port_poles_are_the_linear_models():
    """The port's A (hand free) has the spectrum of symbolic.plant_arrays'
    closed loop with K_h = 0 (path with the camera; cone with rotation
    factors), zero eigenvalues aside."""
    from models.params import paper_design

    for task in ("path", "rcm"):
        kw = paper_design(task, "human")
        kw.update(human_gain=0.0, human_delay=0.0, k_d=0.2)
        pa = symbolic.plant_arrays(task, "human", **kw)
        port = hand_port(task, "human", **kw)
        e1 = np.sort_complex(np.linalg.eigvals(pa.A))
        e2 = np.sort_complex(np.linalg.eigvals(port.A))
        e1, e2 = e1[np.abs(e1) > 1e-9], e2[np.abs(e2) > 1e-9]
        np.testing.assert_allclose(np.sort(np.abs(e1)), np.sort(np.abs(e2)), rtol=1e-9)


def test_lifted_port_h0_equals_tick_port_when_time_invariant():
    """N = 10 with no latency and d = 0 differs from N = 1; but with N = 10
    and k_d = 0 (no fixture) the port is y = beta_h f: H_0 = beta_h."""
    port = hand_port("path", "human", k_d=0.0,
                     **dict(BASE, servo_delay=0.0, sensor_period=10 * T,
                            sensor_latency=10 * T))
    np.testing.assert_allclose(port_response(port, [1.0, 50.0, 900.0]), C * CT, rtol=1e-12)


# ------------------------------------------------------------ validation
@pytest.mark.parametrize("task,kw", [
    ("path", dict(TICK, k_d=0.5)),
    ("path", dict(BASE, servo_delay=0.0, sensor_period=10 * T, sensor_latency=10 * T,
                  k_d=0.1)),
    ("rcm", dict(servo_delay=0.0, k_d=0.5)),
])
def test_random_passive_operators_never_destabilise_certified(task, kw):
    """Random positive-real operators (Tustin mass-spring-damper sums, 1-3
    terms) coupled to certified ports: every closed loop has spectral radius
    <= 1 (1 + 1e-7: the springs' own position modes sit at z = 1)."""
    r = passivity(task, "human", kd_grid=2, **kw)
    assert r.certified
    full = dict(kw)
    from models.params import paper_design
    full = {**paper_design(task, "human"), **kw}
    port = hand_port(task, "human", **full)
    rng = np.random.default_rng(13)
    worst = max(_coupled_radius(port, _random_terms(rng)) for _ in range(40))
    assert worst <= 1 + 1e-7


def test_just_past_kd_max_a_passive_operator_destabilises():
    """Tick port with one tick of sensor latency: Y = beta_h z (z - 1)/(z^2 -
    z + a T), not positive real past kd_max (negative damping at low
    frequency).  A mass tuned to the worst frequency (Colgate-Hogan's
    necessity construction: reactance cancelling Im(1/Y)) destabilises the
    design 0.002 past kd_max; the same mass 0.005 below kd_max does not."""
    base = dict(BASE, servo_delay=0.0, sensor_period=T, sensor_latency=T)
    kd_max = passivity("path", "human", k_d=0.05, kd_grid=20, **base).kd_max
    a = _a(0.3)
    z = np.exp(1j * 0.7)
    port = hand_port("path", "human", k_d=0.3, **base)
    np.testing.assert_allclose(port.response([0.7])[0, 0, 0],
                               C * CT * z * (z - 1) / (z * z - z + a * T), rtol=1e-12)
    th = np.pi * (np.arange(4096) + 0.5) / 4096
    p = hand_port("path", "human", k_d=kd_max + 0.002, **base)
    Y = p.response(th)[:, 0, 0]
    need = -(1 / Y).real
    assert need.max() > 0
    i = np.max(np.nonzero(need >= 0.9 * need.max())[0])
    x = -(1 / Y[i]).imag
    assert x > 0
    mass = [("m", x * T / (2 * np.tan(th[i] / 2)))]
    assert _coupled_radius(p, mass) > 1 + 1e-6
    p_in = hand_port("path", "human", k_d=kd_max - 0.005, **base)
    assert _coupled_radius(p_in, mass) <= 1 + 1e-9


# ------------------------------------------------------------ CLI
@pytest.mark.slow
def test_cli_json_and_errors():
    env = dict(os.environ, PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "passivity.py"),
                          "--task", "path", "--user", "human", "--servo-delay", "0",
                          "--k-d", "0.05", "--json", "--lmi"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert d["passive"] is True and d["damping_margin"] < 0
    assert d["method"] == "symplectic pencil"
    lo, hi = d["damping_margin_bounds"]
    assert lo <= d["damping_margin"] == hi
    assert d["kyp"]["b"] == pytest.approx(hi, rel=1e-6)  # the LMI's cross-check
    assert 0.05 < d["kd_max"] < 0.2 and "Colgate" in d["criterion"]["reference"]
    # the refusal: main() in this process (tests/_programs.py)
    bad = run_program("passivity.py", "--task", "path", "--user", "human", "--c-tau", "2")
    assert bad.returncode == 2 and "--c-tau" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_bad_arguments():
    with pytest.raises(ValueError, match="direction"):
        passivity("path", "human", direction="sideways")
    with pytest.raises(ValueError, match="operator_damping"):
        passivity("path", "human", operator_damping=-1.0)
    with pytest.raises(ValueError, match="n_freq"):
        passivity("path", "human", n_freq=3)


@pytest.mark.parametrize("task,ck", [
    ("path", dict(force_filter_hz=5.0)),
    ("path", dict(virtual_mass=2.0)),
    ("path", dict(velocity_bandwidth_hz=20.0)),
    ("path", dict(force_filter_hz=3.0, virtual_mass=1.0, velocity_bandwidth_hz=30.0)),
    ("rcm", dict(force_filter_hz=5.0, virtual_mass=0.01)),
    ("rcm", dict(velocity_bandwidth_hz=20.0)),
    ("rcm", dict(force_filter_hz=5.0, virtual_mass=0.01, velocity_bandwidth_hz=10.0)),
])
def test_port_poles_with_controller_elements(task, ck):
    """With the controller elements of symbolic.controller the port's A has
    the spectrum of plant_arrays' closed loop (K_h = 0), zeros aside."""
    from models.params import paper_design

    kw = paper_design(task, "human")
    kw.update(human_gain=0.0, human_delay=0.0, k_d=0.2, **ck)
    e1 = np.linalg.eigvals(symbolic.plant_arrays(task, "human", **kw).A)
    e2 = np.linalg.eigvals(hand_port(task, "human", **kw).A)
    e1, e2 = e1[np.abs(e1) > 1e-9], e2[np.abs(e2) > 1e-9]
    np.testing.assert_allclose(np.sort(np.abs(e1)), np.sort(np.abs(e2)), rtol=1e-9)


def test_controller_elements_closed_forms():
    """Tick port, no fixture (k_d = 0), d = 0: the filter alone gives
    Y = beta_h beta_f z / (z - (1 - beta_f)) (by hand), the virtual mass
    the same with beta_m = 1 - exp(-T/(m_v c c_tau)); both positive real
    (Re = beta_h beta (1 - (1 - beta) cos)/|.|^2 >= 0)."""
    th = np.array([0.1, 1.0, 3.0])
    z = np.exp(1j * th)
    bh = C * CT
    bf = 1 - math.exp(-2 * math.pi * 5.0 * T)
    port = hand_port("path", "human", k_d=0.0, force_filter_hz=5.0, **TICK)
    np.testing.assert_allclose(port.response(th)[:, 0, 0], bh * bf * z / (z - 1 + bf),
                               rtol=1e-12)
    bm = 1 - math.exp(-T / (2.0 * C * CT))
    port = hand_port("path", "human", k_d=0.0, virtual_mass=2.0, **TICK)
    np.testing.assert_allclose(port.response(th)[:, 0, 0], bh * bm * z / (z - 1 + bm),
                               rtol=1e-12)
    assert passivity("path", "human", k_d=0.0, virtual_mass=2.0, kd_grid=2, **TICK).passive
    # along D on the cone the turning lag is not derived: refused, named
    with pytest.raises(ValueError, match="velocity_bandwidth_hz"):
        hand_port("rcm", "human", direction="preferred", c=5.0, c_tau=0.3, k_d=0.1,
                  force=0.2, servo_period=T, velocity_bandwidth_hz=20.0)


@pytest.mark.parametrize("d", [0, 1, 2])
def test_cone_velocity_loop_closed_form(d):
    """Cone, k_d = 0, velocity loop only: the twist lags in the base frame,
    which turns by alpha = c F T per tick in the tool's frame, xi[k] = (1 -
    a_v) e^{j alpha} xi[k-1] + a_v e^{j d alpha} beta_h f[k - d], and the
    hand velocity is Re(K_0 xi), K_0 = (e^{j alpha} - 1)/(j alpha) (by hand,
    from symbolic.controller's frames): Y = z^-d (a_v beta_h / 2) [K_0
    e^{j d alpha}/(1 - g e^{j alpha}/z) + conj], g = 1 - a_v."""
    c, ct, fo = 5.0, 0.3, 0.2
    port = hand_port("rcm", "human", c=c, c_tau=ct, k_d=0.0, force=fo, servo_period=T,
                     servo_delay=d * T, velocity_bandwidth_hz=20.0)
    th = np.array([0.01, 0.5, 2.0, 3.1])
    z = np.exp(1j * th)
    al, av, bh = c * fo * T, 1 - math.exp(-2 * math.pi * 20.0 * T), c * ct
    k0 = (np.exp(1j * al) - 1) / (1j * al)
    ref = z ** (-d) * (av * bh / 2) * (
        k0 * np.exp(1j * d * al) / (1 - (1 - av) * np.exp(1j * al) / z)
        + np.conj(k0) * np.exp(-1j * d * al) / (1 - (1 - av) * np.exp(-1j * al) / z))
    np.testing.assert_allclose(port.response(th)[:, 0, 0], ref, rtol=1e-12)


@pytest.mark.parametrize("servo_ticks", [0, 1, 3])
@pytest.mark.parametrize("ck", [dict(velocity_bandwidth_hz=20.0),
                                dict(velocity_bandwidth_hz=3.0, virtual_mass=0.01,
                                     force_filter_hz=5.0)])
def test_cone_velocity_loop_port_closed_by_the_model_arm(servo_ticks, ck):
    """The cone's port with the velocity loop, closed by the linear model's
    arm as an operator on its velocity (analysis.zwidth), has the spectrum
    of symbolic.plant_arrays with that arm (an independent assembly, the
    2-D turning lag of symbolic.controller), to 1e-9, after removing the
    one hidden mode at z = 1 (the operator's copy of the hand position) and
    the zero eigenvalues."""
    from scipy.signal import tf2ss

    from analysis.zwidth import _coupled_matrix, _lift, _model_arm
    from models.params import paper_design

    kw = paper_design("rcm", "human")
    kw.update(human_gain=0.0, human_delay=0.0, k_d=0.1,
              servo_delay=servo_ticks * kw["servo_period"], **ck)
    M, B, K = 2.0, 6.45, 300.0
    e1 = np.linalg.eigvals(symbolic.plant_arrays(
        "rcm", "human", arm_mass=M, arm_damping=B, arm_stiffness=K, **kw).A)
    port = hand_port("rcm", "human", **kw)
    arm = _lift(*tf2ss(*_model_arm(M, B, K, kw["servo_period"], 0.1 ** 2)), 1)
    e2 = np.linalg.eigvals(_coupled_matrix(port, *arm))
    i = int(np.argmin(np.abs(e2 - 1.0)))
    assert abs(e2[i] - 1.0) < 1e-9
    e2 = np.delete(e2, i)
    # zero eigenvalues are defective (delay lines): rounding spreads them to 1e-8
    e1, e2 = e1[np.abs(e1) > 1e-6], e2[np.abs(e2) > 1e-6]
    np.testing.assert_allclose(np.sort(np.abs(e1)), np.sort(np.abs(e2)), rtol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("task,kw", [
    ("path", dict(BASE, servo_delay=0.0, sensor_period=10 * T, sensor_latency=10 * T,
                  k_d=0.13)),
    ("path", dict(BASE, servo_delay=0.0, sensor_period=10 * T, sensor_latency=10 * T,
                  k_d=0.13, force_filter_hz=10.0)),
    ("path", dict(TICK, k_d=0.8)),
])
def test_many_random_passive_operators_never_destabilise_certified(task, kw):
    """The long run: 400 random positive-real operators per certified
    design (lifted camera port with and without a force filter, and the
    tick port near its kd_max 0.827), every closed loop radius <= 1 + 1e-7."""
    r = passivity(task, "human", kd_grid=2, **kw)
    assert r.certified
    port = hand_port(task, "human", **kw)
    rng = np.random.default_rng(2026)
    worst = max(_coupled_radius(port, _random_terms(rng)) for _ in range(400))
    assert worst <= 1 + 1e-7
