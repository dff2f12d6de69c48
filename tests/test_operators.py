"""models.operators in the simulator: time-varying arms and positive-real
impedances, against the simulator's own arm, closed forms, the linear tick
model and the hand port (analysis.passivity), and the validation campaigns
(analysis.operator_validation)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from _programs import run_program

import symbolic
from models.operators import ArmSchedule, Impedance
from models.params import paper_design
from models.simulate import simulate
from models.users import HumanModel

T = 1 / 300
TICK = dict(sensor_period=T, sensor_latency=T)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_KEYS = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
         "sensor_latency", "human_gain", "human_delay", "error_scale")


def _run(operator=None, human=None, **kw):
    base = dict(canonical=True, initial_error=1e-6, duration=1.0, record_stride=1,
                divergence_bound=1.0, progress=False)
    base.update(kw)
    return simulate("path", "human", human=human or HumanModel.canonical(),
                    operator=operator, **base)


# ------------------------------------------------------------ the arm itself
def test_constant_tick_schedule_is_the_human_models_arm_bitwise():
    # the paper-compatible timing is the simulator's arm, term for term
    arm = (1.0, 50.0, 100.0)
    kw = dict(k_d=np.array([0.3, 0.55]), **TICK)
    r1 = _run(human=HumanModel.canonical().with_arm(*arm), **kw)
    r2 = _run(ArmSchedule(*arm), **kw)
    assert np.array_equal(r1.errors, r2.errors)
    assert np.array_equal(r1.forces, r2.forces)


def test_servo_arm_schedule_is_the_backward_euler_impedance():
    # f = M (y - y1)/T + B y + K (e + T y): the same operator as the branch
    # sum mass + damper + spring (two implementations)
    arm = (1.0, 50.0, 100.0)
    kw = dict(k_d=0.3, **TICK)
    r1 = _run(ArmSchedule(*arm, timing="servo"), **kw)
    z = Impedance.from_branches([("mass", arm[0]), ("damper", arm[1]),
                                 ("spring", arm[2])], T)
    r2 = _run(z, **kw)
    e1, e2 = np.asarray(r1.errors), np.asarray(r2.errors)
    assert np.max(np.abs(e1 - e2)) <= 1e-12 * np.max(np.abs(e1))


def test_branch_impedances_closed_forms():
    # backward Euler s = (1 - 1/z)/T of m s, b, k/s, k b/(b s + k), m b s/(m s + b)
    th = np.array([0.01, 0.4, 1.7, 3.0])
    z = np.exp(1j * th)
    s = (1 - 1 / z) / T
    m, b, k = 0.7, 30.0, 400.0
    cases = [([("mass", m)], m * s), ([("damper", b)], b + 0 * s),
             ([("spring", k)], k / s), ([("maxwell", (k, b))], k * b / (b * s + k)),
             ([("inerter", (m, b))], m * b * s / (m * s + b)),
             ([("mass", m), ("maxwell", (k, b)), ("damper", b)],
              m * s + k * b / (b * s + k) + b)]
    for br, want in cases:
        got = Impedance.from_branches(br, T).response(th)[0]
        np.testing.assert_allclose(got, want, rtol=1e-12)
        assert np.all(got.real >= -1e-12 * np.abs(got))  # positive real


def test_cayley_impedance_is_positive_real_closed_form():
    # Z = R (1 + G)/(1 - G), G = g/(z - p) + d: Re Z = R (1 - |G|^2)/|1 - G|^2
    p, g, d, R = 0.6, 0.2, 0.3, 50.0
    th = np.linspace(0.01, 3.1, 50)
    z = np.exp(1j * th)
    G = g / (z - p) + d
    zz = Impedance.cayley([[p]], [1.0], [g], d, R, T)
    np.testing.assert_allclose(zz.response(th)[0], R * (1 + G) / (1 - G), rtol=1e-12)
    np.testing.assert_allclose(zz.response(th)[0].real,
                               R * (1 - np.abs(G) ** 2) / np.abs(1 - G) ** 2, rtol=1e-10)
    assert zz.feedthrough()[0] == pytest.approx(R * (1 + d) / (1 - d), rel=1e-14)
    with pytest.raises(ValueError, match="G must be stable"):
        Impedance.cayley([[p]], [1.0], [0.5], d, R, T)  # |G(1)| = 1.55


def test_implicit_hand_velocity_satisfies_the_operator_at_every_tick():
    # no servo delay: f[k] depends on y[k] = (e[k+1] - e[k])/T; the recorded
    # normal force must equal -(b y[k] + m (y[k] - y[k-1])/T) at every tick
    # (straight path: the normal is y, the error is the tool's y)
    m, b = 2.0, 40.0
    z = Impedance.from_branches([("mass", m), ("damper", b)], T)
    r = _run(z, k_d=0.5, servo_delay=0.0, human_gain=0.0, human_delay=0.0,
             sensor_period=T, sensor_latency=0.0, initial_error=1e-4)
    e = np.asarray(r.errors).ravel()
    fn = np.asarray(r.forces)[:, 1].ravel()
    y = np.diff(e) / T
    y1 = np.concatenate([[0.0], y[:-1]])
    want = -(b * y + m * (y - y1) / T)
    scale = np.max(np.abs(want))
    assert scale > 0.01  # the operator does push
    assert np.max(np.abs(fn[:-1] - want)) <= 1e-9 * scale


# ------------------------------------------------------------ linear models
def test_jumping_arm_obeys_the_time_varying_tick_model():
    # random jumps between two box vertices every 1-5 ticks: the simulator's
    # errors satisfy e[k+2] = e[k+1] + T A_k[1] . x_k with A_k the linear
    # tick model (symbolic.plant_arrays) of the arm in force at tick k
    p = paper_design("path", "human")
    p.update(TICK)
    arms = [(0.5, 2.0, 1000.0), (1.5, 50.0, 100.0)]
    k_d = 0.5
    A = [np.asarray(symbolic.plant_arrays("path", "human", k_d=k_d, arm_mass=a[0],
                                          arm_damping=a[1], arm_stiffness=a[2],
                                          **{k: p[k] for k in _KEYS}).A) for a in arms]
    rng = np.random.default_rng(3)
    which = np.repeat(rng.integers(0, 2, 200), rng.integers(1, 6, 200))[:300]
    sched = ArmSchedule(*[np.array([arms[w][i] for w in which]) for i in range(3)])
    r = _run(sched, k_d=k_d, initial_error=1e-9, **TICK)
    e = np.asarray(r.errors).ravel()
    m = A[0].shape[0] - 2
    worst = 0.0
    for k in range(m, 298):
        x = np.concatenate([[e[k], 0.0], e[k - 1:k - m - 1 if k > m else None:-1]])
        pred = e[k + 1] + T * (A[which[k]][1] @ x)
        worst = max(worst, abs(e[k + 2] - pred) / np.abs(e[k - 3:k + 3]).max())
    assert worst < 1e-9


def test_servo_rate_operator_growth_is_the_coupled_port_radius():
    # tick port with one tick of latency past its kd_max: a nearly lossless
    # mass destabilises it; the simulator's envelope grows per tick at
    # ln rho of the hand port (analysis.passivity.hand_port) closed with the
    # operator (analysis.operator_validation.coupled_radius), and the same
    # mass 0.05 below kd_max decays at its (smaller) radius
    from analysis.operator_validation import _tustin_like, coupled_radius
    from analysis.passivity import hand_port

    base = paper_design("path", "human")
    base.update(servo_delay=0.0, sensor_period=T, sensor_latency=T, human_gain=0.0,
                human_delay=0.0)
    base.pop("k_d")
    op = _tustin_like("mass", 23.16, 1e-3, T)
    for k_d, e0 in ((0.627, 1e-9), (0.55, 1e-6)):
        rho = coupled_radius(hand_port("path", "human", k_d=k_d, **base), op)
        r = _run(op, k_d=k_d, initial_error=e0, duration=2.0, **base)
        assert not r.diverged.any()
        e = np.abs(np.asarray(r.errors).ravel())
        env = np.array([e[i:i + 60].max() for i in range(0, e.size - 60, 60)])
        h = len(env) // 2
        got = np.log(env[-1] / env[h]) / ((len(env) - 1 - h) * 60)
        assert got == pytest.approx(np.log(rho), rel=0.15), (k_d, rho)
        assert np.sign(got) == np.sign(np.log(rho))


# ------------------------------------------------------------ bad input
def test_bad_operators_are_refused_naming_the_argument():
    with pytest.raises(ValueError, match="mass"):
        ArmSchedule(-1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="timing"):
        ArmSchedule(1.0, 1.0, 1.0, timing="late")
    with pytest.raises(ValueError, match="mass has 2 ticks, the schedule 3"):
        ArmSchedule([1.0, 2.0], 1.0, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="Schur"):
        Impedance([[1.0]], [1.0], [1.0], 1.0, 0.0, T)
    with pytest.raises(ValueError, match="branch kind"):
        Impedance.from_branches([("spring-ish", 1.0)], T)
    with pytest.raises(ValueError, match="operator= is only used with task='path'"):
        simulate("rcm", "human", operator=ArmSchedule(1.0, 1.0, 1.0), duration=0.1,
                 progress=False)
    with pytest.raises(ValueError, match="not both"):
        _run(ArmSchedule(1.0, 1.0, 1.0), human=HumanModel.canonical().with_arm())
    with pytest.raises(ValueError, match="servo_period"):
        _run(Impedance.from_branches([("damper", 1.0)], T / 2))
    with pytest.raises(ValueError, match="operator members"):
        _run(ArmSchedule(np.ones((2, 3)), 1.0, 1.0), k_d=np.array([0.1, 0.2]))


# ------------------------------------------------------------ campaigns
@pytest.mark.slow
def test_box_campaign_certified_inside_worst_destabilises_outside():
    # the certified robust set (Edge Theorem) of a small box; 8 vertices,
    # 2 random, 2 of each time-varying kind
    from analysis.operator_validation import validate_box

    v = validate_box(dict(arm_mass=(0.5, 1.0), arm_damping=(2.0, 50.0),
                          arm_stiffness=(100.0, 1000.0)), n_random=2, n_each=2,
                     duration=2.0)
    assert v.certificate["certified"]
    assert v.stable_inside and v.unstable_outside
    assert max(g["late_initial"] for g in v.ratio_inside.values()) < 1e-2
    assert v.ratio_outside["late_initial"] > 1.0
    assert v.linear["max_radius_inside_constant"] < 1 < v.linear["radius_outside_worst"]
    json.dumps(v.to_dict())


@pytest.mark.slow
def test_passive_campaign_tick_latency():
    from analysis.operator_validation import validate_passive

    v = validate_passive("tick-latency", n_operators=8, duration=2.0)
    assert v.certificate["certified"] and v.stable_inside and v.unstable_outside
    assert v.linear["max_radius_inside"] < 1.0
    assert v.linear["radius_outside_worst"] > 1.0
    json.dumps(v.to_dict())


@pytest.mark.slow
def test_cli_json_and_bad_options():
    cmd = [sys.executable, os.path.join(ROOT, "scripts", "validate_operators.py")]
    r = subprocess.run(cmd + ["--campaign", "passive", "--designs", "tick", "--operators",
                              "4", "--duration", "0.5", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["sound"] is True and doc["campaigns"][0]["kind"] == "passive"
    # the refusal: main() in this process (tests/_programs.py)
    r = run_program("validate_operators.py", "--operators", "0")
    assert r.returncode == 2 and "--operators" in r.stderr


@pytest.mark.slow
def test_passive_campaign_damped_class():
    # not positive real at k_d 0.65 (damping margin 135.6 N s/m): certified for
    # operators with at least 145 N s/m (analysis.passivity's damped port);
    # random PR operators plus that damper decay, the worst lossless mass
    # without it destabilises (linear and simulated), and past kd_max(145)
    # the worst operator with the damper grows
    from analysis.operator_validation import validate_passive

    v = validate_passive("tick-latency-damped", n_operators=6, duration=2.0)
    assert v.certificate["operator_damping"] == 145.0
    assert v.certificate["damping_margin"] > 130.0
    assert v.stable_inside and v.unstable_outside
    u = v.linear["undamped_worst"]
    assert u["radius_inside"] > 1.0 and u["late_initial_inside"] > 1.0


def test_servo_operator_plant_closed_form_and_the_simulator():
    # servo_operator_plant: at k_d = 0, K_h = 0 and a mass M alone the loop is
    # v[k] = -beta_h (M/T)(v[k-1] - v[k-2]) (y[k] = v[k-1], d = 1):
    # z^2 + a z - a, a = beta_h M / T (by hand), unstable above a = 1/2
    from analysis.operator_validation import servo_operator_plant

    p = paper_design("path", "human")
    p.update(TICK)
    p.pop("k_d")
    bh = p["c"] * p["c_tau"]
    for M in (1.0, 1.5):
        z = Impedance.from_branches([("mass", M)], T)
        lam = np.linalg.eigvals(servo_operator_plant(z, k_d=0.0, **dict(p, human_gain=0.0)))
        a = bh * M / T
        for root in np.roots([1.0, a, -a]):
            assert np.min(np.abs(lam - root)) < 1e-9
    # with the operator's K_h and delay: the simulator's growth per tick is
    # ln rho of the linear loop (1 kg, 50 N s/m, 100 N/m; its stable set ends
    # at 0.5123 with the servo timing against 0.657 with the tick timing)
    arm = Impedance.from_branches([("mass", 1.0), ("damper", 50.0), ("spring", 100.0)], T)

    def radius(z, k_d):
        return np.abs(np.linalg.eigvals(servo_operator_plant(z, k_d=k_d, **p))).max()
    # the ends DERIVATION.md section 7 quotes (servo timing; the tick timing's
    # are the point sets of analysis.stable_kd_intervals, 0.657 and 0.6263)
    assert radius(arm, 0.5122) < 1 < radius(arm, 0.5124)
    vb = Impedance.from_branches([("mass", 0.554), ("damper", 6.45), ("spring", 135.0)], T)
    assert radius(vb, 0.6102) < 1 < radius(vb, 0.6104)
    for k_d, e0 in ((0.45, 1e-9), (0.55, 1e-12)):
        rho = np.abs(np.linalg.eigvals(servo_operator_plant(arm, k_d=k_d, **p))).max()
        r = _run(ArmSchedule(1.0, 50.0, 100.0, timing="servo"), k_d=k_d, initial_error=e0,
                 duration=1.5, **TICK)
        assert not r.diverged.any()
        e = np.abs(np.asarray(r.errors).ravel())
        env = np.array([e[i:i + 30].max() for i in range(0, e.size - 30, 30)])
        h = len(env) // 2
        got = np.log(env[-1] / env[h]) / ((len(env) - 1 - h) * 30)
        assert got == pytest.approx(np.log(rho), rel=0.1, abs=1e-3)
        assert np.sign(got) == np.sign(np.log(rho))


def test_box_certificate_is_for_the_tick_timing_arm():
    # the certified box set [0, 0.6222) (tick timing) at k_d 0.6: the 1.5 kg
    # vertex with the servo timing is unstable (linear radius 1.055 at k_d = 0,
    # 1.22 at 0.6) and grows in the simulator, where the tick timing decays
    from analysis.operator_validation import servo_operator_plant

    p = paper_design("path", "human")
    p.update(TICK)
    p.pop("k_d")
    arm = (1.5, 2.0, 100.0)
    z = Impedance.from_branches([("mass", arm[0]), ("damper", arm[1]),
                                 ("spring", arm[2])], T)
    for k_d in (0.0, 0.3, 0.6):
        assert np.abs(np.linalg.eigvals(servo_operator_plant(z, k_d=k_d, **p))).max() > 1.05
    rs = _run(ArmSchedule(*arm, timing="servo"), k_d=0.6, duration=1.0, **TICK)
    rt = _run(ArmSchedule(*arm), k_d=0.6, duration=1.0, **TICK)
    es, et = (np.abs(np.asarray(r.errors).ravel()) for r in (rs, rt))
    assert rs.diverged.any() or es[-30:].max() > 1e-6
    assert et[-30:].max() < 1e-8


def test_implicit_solve_with_an_unstable_member():
    # no servo delay: one member past kd_max of the tick port (a T = 7.9 > 2,
    # the damped port's pole 1 - a T/(1 + b c c_tau) = -6.7) grows into the
    # law's limit cycle (6.8e-6 m) and, with a bound below it, is stopped as
    # diverged; the solve goes on for the other, which decays
    z = Impedance.from_branches([("damper", 20.0)], T)
    kw = dict(k_d=np.array([0.5, 0.95]), servo_delay=0.0, human_gain=0.0, human_delay=0.0,
              sensor_period=T, sensor_latency=0.0, duration=1.0)
    r = _run(z, **kw)
    e = np.abs(np.asarray(r.errors))
    assert e[-1, 0] < 1e-12 and e[-30:, 1].max() > 1e-6
    r = _run(z, divergence_bound=3e-6, **kw)
    assert list(r.diverged) == [False, True]
    assert abs(np.asarray(r.errors)[-1, 0]) < 1e-12


def test_a_stopped_member_does_not_move_the_operator():
    # regression: a diverged (stopped) member's operator saw its unmasked
    # command velocity with the servo timing, which kept growing to overflow
    # (RuntimeWarnings in the batch); its hand velocity is now 0
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = _run(ArmSchedule(np.array([[1.5, 0.5]]), 2.0, 100.0, timing="servo"),
                 k_d=0.6, duration=6.0, **TICK)
    assert list(r.diverged) == [True, False]
