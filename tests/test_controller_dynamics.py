"""The admittance controller's own dynamics (issue 13): force filter,
virtual mass, velocity loop, in the sympy derivation, the plants and the
simulator.

Reference values: closed forms written by hand in this file (the delay-free
first-order loops and the rotating velocity lag), sympy's ``dsolve`` against
the hand solution of the lag ODE, and the simulator with the same dynamics
(stability boundaries in ``k_d``, :func:`analysis.validate.validate_boundaries`).
"""

import math

import numpy as np
import pytest
from _programs import run_program
import sympy as sp

from models.simulate import simulate
from models.users import HumanModel
from symbolic.plants import characteristic_coefficients, plant_arrays

T = 1 / 300
PATH = dict(c=0.004, c_tau=0.3, force=2.0, error_scale=22360.68,
            servo_period=T)
CONE = dict(c=5.0, c_tau=0.3, force=2.0, error_scale=1.0, servo_period=T)
ELEMENTS = (dict(force_filter_hz=5.0), dict(virtual_mass=2.0),
            dict(velocity_bandwidth_hz=10.0))


# --------------------------------------------------------------------------
# sympy derivation
# --------------------------------------------------------------------------
@pytest.mark.slow
def test_lag_discretisation_is_the_hand_solution():
    from symbolic.derive_controller import controller_dynamics, first_order_zoh

    tau, Ts = sp.Symbol("tau", positive=True), sp.Symbol("T", positive=True)
    # hand: y(t) = u + (y0 - u) exp(-t/tau) -> beta = 1 - exp(-T/tau)
    assert sp.simplify(first_order_zoh() - (1 - sp.exp(-Ts / tau))) == 0
    cd = controller_dynamics("path")
    fc = sp.Symbol("f_c", positive=True)
    assert sp.simplify(cd.force_filter_gain - (1 - sp.exp(-2 * sp.pi * fc * Ts))) == 0


@pytest.mark.parametrize("task", ["path", "rcm"])
def test_virtual_mass_linearisation(task):
    """The normal velocity relaxes to the massless law's with time constant
    m_v c c_tau (the brief's claim, derived from the 6-D update)."""
    from symbolic.derive_controller import controller_dynamics

    cd = controller_dynamics(task)
    c, ct, mv = (sp.Symbol(n, positive=True) for n in ("c", "c_tau", "m_v"))
    assert sp.simplify(cd.mass_time_constant.subs(
        {sp.Symbol("c_tau", nonnegative=True): ct}) - mv * c * ct) == 0
    for key in ("e_m", "f_h"):  # every input scaled by the same 1 - e2
        assert sp.simplify(cd.mass_input[key] - cd.mass_gain) == 0
    assert cd.kappa_projection


# --------------------------------------------------------------------------
# plants: defaults, closed forms
# --------------------------------------------------------------------------
@pytest.mark.parametrize("task,kw", [("path", PATH), ("rcm", CONE)])
def test_defaults_are_todays_model_bitwise(task, kw):
    base = dict(k_d=np.array([0.05, 0.3]), servo_delay=T, sensor_period=3 * T,
                sensor_latency=3 * T, human_gain=1.0, human_delay=6 * T,
                arm_mass=0.5, arm_damping=6.0, arm_stiffness=100.0, **kw)
    a = plant_arrays(task, "human", **base)
    b = plant_arrays(task, "human", force_filter_hz=None, virtual_mass=0.0,
                     velocity_bandwidth_hz=None, **base)
    assert np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B)
    assert a.state_names == b.state_names


def _lag(f):
    return -math.expm1(-2 * math.pi * f * T)


def test_velocity_loop_closed_form_path():
    """Perfect user, no delay: w' = (1-al) w - al a e, e' = e + T w', so
    z^2 - (2 - al - T al a) z + (1 - al) (hand)."""
    kd = 0.2
    a = 0.004 * 0.7 * 2.0 * 22360.68 * kd / (1 - kd)
    al = _lag(10.0)
    p = characteristic_coefficients("path", "perfect", k_d=kd, servo_delay=0.0,
                                    velocity_bandwidth_hz=10.0, **PATH)
    ref = [1.0, -(2 - al - T * al * a), 1 - al]
    assert np.allclose(p, ref, rtol=0, atol=1e-13)


def test_virtual_mass_closed_form_path():
    """The same loop with the mass's lag beta_m = 1 - exp(-T/(m c c_tau))."""
    kd, mv = 0.2, 2.0
    a = 0.004 * 0.7 * 2.0 * 22360.68 * kd / (1 - kd)
    bm = -math.expm1(-T / (mv * 0.004 * 0.3))
    p = characteristic_coefficients("path", "perfect", k_d=kd, servo_delay=0.0,
                                    virtual_mass=mv, **PATH)
    assert np.allclose(p, [1.0, -(2 - bm - T * bm * a), 1 - bm], atol=1e-13)


def test_force_filter_closed_form_path():
    """Operator, no delays: y' = (1-b) y - b K e, e' = e - T a e + T c c_tau
    y', so z^2 - (2 - b - T a - T b h) z + (1 - b)(1 - T a), h = c c_tau K
    (hand)."""
    kd, K = 0.1, 300.0
    a = 0.004 * 0.7 * 2.0 * 22360.68 * kd / (1 - kd)
    h = 0.004 * 0.3 * K
    b = _lag(5.0)
    p = characteristic_coefficients("path", "human", k_d=kd, servo_delay=0.0,
                                    human_gain=K, force_filter_hz=5.0, **PATH)
    ref = [1.0, -(2 - b - T * a - T * b * h), (1 - b) * (1 - T * a)]
    assert np.allclose(p, ref, atol=1e-13)


def test_rotating_velocity_lag_closed_form_cone():
    """Cone, perfect user, no delay, base-frame lag: the rate is
    al (sin alpha/alpha) z (z - rho) / (z^2 - 2 rho cos alpha z + rho^2) of
    the command (rho = 1 - al; hand, from Re(K_0 xi) with xi turning by
    e^{j alpha} per tick), so the polynomial is (z - 1)(z^2 - 2 rho cos
    alpha z + rho^2) + T a al (sin alpha/alpha) z (z - rho)."""
    kd = 0.5
    c, F = CONE["c"], CONE["force"]
    a = c * 0.7 * F * 1.0 * kd / (1 - kd)
    al, alpha = _lag(3.0), c * F * T
    rho = 1 - al
    den = np.polymul([1, -1], [1, -2 * rho * math.cos(alpha), rho ** 2])
    num = T * a * al * math.sin(alpha) / alpha * np.array([0, 1, -rho, 0])
    p = characteristic_coefficients("rcm", "perfect", k_d=kd, servo_delay=0.0,
                                    velocity_bandwidth_hz=3.0, **CONE)
    assert np.allclose(p, den + num, atol=1e-13)


@pytest.mark.parametrize("task,kw", [("path", PATH), ("rcm", CONE)])
@pytest.mark.parametrize("N", [1, 3])
def test_instant_elements_give_todays_poles(task, kw, N):
    """Cut-offs far above the tick rate (beta = 1 exactly) leave the poles
    of today's model and add poles at 0 only (a check of the assembly, the
    2-D rotating states included)."""
    base = dict(k_d=0.08, servo_delay=3 * T, sensor_period=N * T,
                sensor_latency=N * T, human_gain=1.0, human_delay=6 * T,
                arm_mass=0.5, arm_damping=6.45, arm_stiffness=135.0, **kw)
    p0 = np.sort(np.abs(np.linalg.eigvals(plant_arrays(task, "human", **base).A)))
    p1 = np.sort(np.abs(np.linalg.eigvals(plant_arrays(
        task, "human", force_filter_hz=1e9, virtual_mass=1e-30,
        velocity_bandwidth_hz=1e9, **base).A)))
    assert np.allclose(p1[p1.size - p0.size:], p0, atol=1e-9)
    assert np.all(p1[:p1.size - p0.size] < 1e-6)


def test_loop_stays_affine_rank_one():
    from analysis._common import _g_from_kd  # noqa: F401  (the machinery's g)
    from analysis.stability import _affine_rank_one

    kd = np.array([0.0, 0.5, 0.2, 0.75])
    g = kd / (1 - kd)
    pa = plant_arrays("rcm", "human", k_d=kd, servo_delay=10 * T,
                      human_gain=0.2, human_delay=45 * T, force_filter_hz=5.0,
                      virtual_mass=0.01, velocity_bandwidth_hz=3.0, **CONE)
    A0, u, v, aerr, rerr = _affine_rank_one(pa.A[None], g)
    assert aerr[0] < 1e-10 and rerr[0] < 1e-10


@pytest.mark.parametrize("kw,msg", [
    (dict(force_filter_hz=0.0), "force_filter_hz"),
    (dict(force_filter_hz=-1.0), "force_filter_hz"),
    (dict(virtual_mass=-0.1), "virtual_mass"),
    (dict(velocity_bandwidth_hz=math.inf), "velocity_bandwidth_hz"),
    # found by the session's CLI fuzzing: a subnormal per-tick gain stopped the
    # eigenvalue solver ("Eigenvalues did not converge", naming nothing)
    (dict(force_filter_hz=1e-300), r"force_filter_hz=1e-300 is outside \[1e-06, inf\)"),
    (dict(velocity_bandwidth_hz=1e-9), r"velocity_bandwidth_hz=1e-09 is outside \[1e-06"),
])
def test_bad_values_name_the_keyword(kw, msg):
    with pytest.raises(ValueError, match=msg):
        plant_arrays("path", "perfect", k_d=0.1, **PATH, **kw)
    with pytest.raises(ValueError, match=msg):
        simulate("path", "perfect", duration=0.1, progress=False, **kw)


def test_structure_method_refused():
    with pytest.raises(ValueError, match="controller"):
        characteristic_coefficients("path", "perfect", k_d=0.1,
                                    force_filter_hz=5.0, method="structure",
                                    **PATH)


# --------------------------------------------------------------------------
# simulator
# --------------------------------------------------------------------------
def test_simulator_defaults_bitwise():
    kw = dict(k_d=0.1, duration=0.5, progress=False, initial_error=1e-4)
    a = simulate("path", "human", **kw)
    b = simulate("path", "human", force_filter_hz=None, virtual_mass=0.0,
                 velocity_bandwidth_hz=None, **kw)
    assert np.array_equal(a.errors, b.errors)


def test_bandwidth_is_the_velocity_lag():
    kw = dict(k_d=0.1, duration=0.5, progress=False, initial_error=1e-4,
              canonical=True)
    a = simulate("rcm", "perfect", velocity_lag=1 / (2 * math.pi * 7.0), **kw)
    b = simulate("rcm", "perfect", velocity_bandwidth_hz=7.0, **kw)
    assert np.array_equal(a.errors, b.errors)
    with pytest.raises(ValueError, match="velocity_lag"):
        simulate("rcm", "perfect", velocity_lag=0.01, velocity_bandwidth_hz=7.0,
                 **kw)


_ARM = HumanModel.canonical().with_arm()  # van Beek et al. 2015


def _validate(task, res, **params):
    from analysis.validate import ValidationCase, validate_boundaries

    out = validate_boundaries([ValidationCase.make(task, "human", **params)],
                              resolution=res, points=6, human=_ARM)
    assert not out.excluded
    return out.cases[0]


@pytest.mark.parametrize("params", [
    dict(force_filter_hz=5.0), dict(virtual_mass=2.0),
    dict(velocity_bandwidth_hz=10.0)])
def test_boundary_against_simulator_path(params):
    """Canonical straight path with the arm: the simulated boundary within
    1 % in g of the linear model's (the simulator with the same dynamics)."""
    c = _validate("path", 0.01, **params)
    assert c.rel_disagreement_g < 0.01, c


# The cone's validations below at resolution 0.02 (the horizon that
# resolves 2 % in g, down to the plan's floor of 8 windows): 5.0 / 7.0 / 9.6
# s of motion (was 5.0 / 8.4 / 13.4 s; the filter's case is the same run) and
# 11.2 / 11.6 s for the multirate test (was 16.1 / 15.2 s).  The relative
# disagreement in g read: 9.2e-6 / 4.2e-5 / 3.8e-5 and 1.3e-4 / 2.3e-6 (was
# 9.2e-6 / 3.7e-5 / 1.5e-5 and 1.5e-5 / 1.5e-5), against the 1 % the tests
# require; a 10 % error in the simulator's virtual mass (1.7e-2 - 2.0e-2)
# or a 20 % one in its velocity lag (1.5e-2) fails them at either resolution.
_CONE_RES = 0.02


@pytest.mark.slow
@pytest.mark.parametrize("params", [
    dict(force_filter_hz=5.0), dict(virtual_mass=0.01),
    dict(velocity_bandwidth_hz=3.0)])
def test_boundary_against_simulator_cone(params):
    """Exact-rotation cone with the arm, 2 N m and 10 ticks of delay (the
    turn during a command's wait is 0.35 rad): within 1 % in g.  Without
    the elements the cone with this arm has no stable k_d at all."""
    c = _validate("rcm", _CONE_RES, force=2.0, servo_delay=10 * T, **params)
    assert c.rel_disagreement_g < 0.01, c


def test_cone_with_arm_has_no_stable_kd_without_elements():
    from analysis.stability import stable_kd_intervals

    arm = dict(arm_mass=_ARM.arm_mass, arm_damping=_ARM.arm_damping,
               arm_stiffness=_ARM.arm_stiffness, lever_arm=_ARM.lever_arm)
    assert stable_kd_intervals("rcm", "human", **arm).intervals == ()
    s = stable_kd_intervals("rcm", "human", force_filter_hz=5.0, **arm)
    assert len(s.intervals) == 1 and s.intervals[0][1] > 0.99


# --------------------------------------------------------------------------
# plumbing: analyses, CLIs, TOML
# --------------------------------------------------------------------------
def test_arm_radius_with_elements():
    """With an instant filter the tick model's radius is the closed form's
    (path: no rotation factor); a 5 Hz filter makes the cone's arm loop
    stable (radius 1.789 without)."""
    from analysis.full_model import arm_admittance_radius

    assert arm_admittance_radius("path", force_filter_hz=1e9) == pytest.approx(
        arm_admittance_radius("path"), rel=1e-9)
    assert arm_admittance_radius("rcm") > 1.78
    assert arm_admittance_radius("rcm", force_filter_hz=5.0) < 1.0


def test_gain_map_controller_axis():
    """k_d against the filter cut-off on the cone with the arm: eigvals per
    cell against the map."""
    from analysis.gainmap import AXES, gain_map, parameter_unit

    assert {"force_filter_hz", "virtual_mass", "velocity_bandwidth_hz"} <= set(AXES)
    assert parameter_unit("virtual_mass", "rcm") == "kg m^2"
    arm = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)
    m = gain_map("rcm", "human", x=("force_filter_hz", 2.0, 40.0, 3),
                 y=("k_d", 0.05, 0.9, 3), boundary=False, **arm)
    for i, kd in enumerate(m.y):
        for j, fc in enumerate(m.x):
            A = plant_arrays("rcm", "human", k_d=kd, c=5.0, c_tau=0.3, force=0.2,
                             servo_period=T, servo_delay=T, human_gain=0.2,
                             human_delay=0.15, force_filter_hz=fc, **arm).A
            assert m.spectral_radius[i, j] == pytest.approx(
                np.abs(np.linalg.eigvals(A)).max(), rel=1e-9)
    assert not m.paper_point_in_map  # the paper has no filter (infinite f_c)


@pytest.mark.slow
def test_cli_options(tmp_path):
    # the programs' main() in this process (tests/_programs.py; both run in a
    # new interpreter in test_analysis_cli.py and test_gate_hostile.py)
    import json

    arm = ["--arm-mass", "0.554", "--arm-damping", "6.45", "--arm-stiffness", "135"]
    out = run_program("stable_kd.py", "--task", "rcm", "--user", "human", *arm,
                      "--force-filter-hz", "5", "--json")
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert "0.9975" in json.dumps(res)
    bad = run_program("stable_kd.py", "--task", "path", "--user", "human",
                      "--virtual-mass", "-1")
    assert bad.returncode == 2 and "--virtual-mass" in bad.stderr
    toml = tmp_path / "d.toml"
    toml.write_text('[[design]]\nname = "x"\ntask = "rcm"\nuser = "human"\n'
                    'arm_mass = 0.554\n'
                    'arm_damping = 6.45\narm_stiffness = 135.0\n'
                    'velocity_bandwidth_hz = 0.0\n')
    bad = run_program("check_margins.py", str(toml))
    assert bad.returncode == 2 and "velocity_bandwidth_hz=0" in bad.stderr


@pytest.mark.slow
def test_numeric_gains_are_the_sympy_derivation():
    """symbolic.controller's numpy gains against the lambdified sympy
    derivation at random values (the link between the two)."""
    from symbolic.controller import _lag_coefficients, controller_dynamics
    from symbolic.derive_controller import controller_dynamics as derived

    cd = derived("path")
    Ts, fc, fv = sp.Symbol("T", positive=True), sp.Symbol("f_c", positive=True), \
        sp.Symbol("f_v", positive=True)
    c, ct, mv = sp.Symbol("c", positive=True), sp.Symbol("c_tau", nonnegative=True), \
        sp.Symbol("m_v", positive=True)
    bf = sp.lambdify((Ts, fc), cd.force_filter_gain)
    bv = sp.lambdify((Ts, fv), cd.velocity_loop_gain)
    bm = sp.lambdify((Ts, c, ct, mv), cd.mass_gain)
    rng = np.random.default_rng(5)
    for _ in range(20):
        Tv, f1, f2 = rng.uniform(1e-4, 1e-2), rng.uniform(0.1, 100), rng.uniform(0.1, 100)
        cv, ctv, m = rng.uniform(1e-3, 10), rng.uniform(0.05, 1), rng.uniform(1e-3, 5)
        el = controller_dynamics(f1, m, f2)
        g = _lag_coefficients(el, Tv, np.asarray(cv), np.asarray(ctv))
        assert float(g[0]) == pytest.approx(bf(Tv, f1), rel=1e-12)
        assert float(g[1]) == pytest.approx(bm(Tv, cv, ctv, m), rel=1e-12)
        assert float(g[2]) == pytest.approx(bv(Tv, f2), rel=1e-12)


def test_closed_loop_and_fixture_loop_take_the_keywords():
    import control

    from symbolic.plants import closed_loop, fixture_loop

    kw = dict(k_d=0.3, servo_delay=2 * T, human_gain=0.2, human_delay=3 * T,
              force_filter_hz=5.0, virtual_mass=0.01, velocity_bandwidth_hz=3.0,
              **CONE)
    cl = closed_loop("rcm", "human", **kw)
    pa = plant_arrays("rcm", "human", **kw)
    assert np.array_equal(cl.A, pa.A) and "w.re" in pa.state_names
    fb = control.feedback(fixture_loop("rcm", "human", **kw), 1)
    assert np.allclose(np.sort_complex(fb.poles()), np.sort_complex(cl.poles()),
                       atol=1e-9)


@pytest.mark.slow
def test_boundary_against_simulator_cone_multirate_all_elements():
    """The cone at N = 4, L = 1, d = 3 with the mass and the base-frame
    velocity loop (the 2-D rotating states inside the frame lifting), and
    all three elements at d = 10: within 1 % in g of the simulator."""
    c = _validate("rcm", _CONE_RES, force=2.0, servo_delay=3 * T, sensor_period=4 * T,
                  sensor_latency=4 * T, velocity_bandwidth_hz=3.0, virtual_mass=0.01)
    assert c.rel_disagreement_g < 0.01, c
    c = _validate("rcm", _CONE_RES, force=2.0, servo_delay=10 * T, force_filter_hz=5.0,
                  virtual_mass=0.01, velocity_bandwidth_hz=3.0)
    assert c.rel_disagreement_g < 0.01, c


def test_run_check_uses_the_controller_elements():
    """check_run's linear radius includes the run's filter, mass and
    velocity lag: the cone with the van Beek arm is unstable without (1.789)
    and stable with a 5 Hz filter."""
    from analysis.runcheck import _linear_radius

    arm = HumanModel.canonical().with_arm()
    kw = dict(k_d=0.08, duration=0.05, progress=False, canonical=True, human=arm)
    r0 = simulate("rcm", "human", **kw)
    r1 = simulate("rcm", "human", force_filter_hz=5.0, **kw)
    r2 = simulate("rcm", "human", velocity_lag=1 / (2 * math.pi * 10.0), **kw)
    assert _linear_radius(r0)[0] > 1.78
    assert _linear_radius(r1)[0] == pytest.approx(0.99152, abs=1e-5)
    assert _linear_radius(r2)[0] == pytest.approx(0.99188, abs=1e-5)
    # the verdict is proved on the closed form (the arm alone: 1.789, far
    # from 1) and, with the controller's elements (no closed form: an
    # eigenvalue radius, 0.0085 from 1 by the reference above), by the Stein
    # certificate of the closed-loop matrix (analysis.matrix_verdict)
    from analysis.runcheck import check_run

    c0, c1 = check_run(r0), check_run(r1)
    assert c0.linear_proved and not c0.linear_stable and "not proved" not in c0.note
    assert c1.linear_proved and c1.linear_stable and "not proved" not in c1.note
    assert c1.as_dict()["linear_proved"] is True
