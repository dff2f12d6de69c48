"""Plants of the linearised fixture loop: closed forms and python-control.

References used here are independent of the code under test: the hand
derived stability boundary of the delay-free loop (see the docstring of
``test_kd_boundary_closed_form``) and python-control's own ``feedback``.
"""

import control
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from models.params import PIXELS_PER_METRE, paper_design
from symbolic import (
    PlantArrays,
    closed_loop,
    fixture_loop,
    plant_arrays,
)

TASK_USERS = [(t, u) for t in ("path", "rcm") for u in ("perfect", "human")]


def _match(p, q):
    """Largest distance of an optimal one-to-one matching of two pole sets."""
    p, q = np.asarray(p), np.asarray(q)
    assert p.shape == q.shape
    cost = np.abs(p[:, None] - q[None, :])
    i, j = linear_sum_assignment(cost)
    return cost[i, j].max()


def _random_design(rng, task, user, *, small=True):
    """A random parameter point with small whole-tick delays."""
    T = float(rng.choice([1e-3, 1 / 300, 5e-3]))
    N = int(rng.integers(1, 5))
    kw = dict(
        c=float(rng.uniform(0.5, 2.0) * (0.004 if task == "path" else 5.0)),
        c_tau=float(rng.uniform(0.05, 0.95)),
        k_d=float(rng.uniform(0.01, 0.3)),
        force=float(rng.uniform(0.5, 2.0) * (2.0 if task == "path" else 0.2)),
        servo_period=T,
        servo_delay=int(rng.integers(0, 4)) * T,
        sensor_period=N * T,
        sensor_latency=int(rng.integers(0, 3)) * N * T,
        error_scale=float(rng.choice([1.0, 1000.0]) if task == "path" else 1.0),
    )
    if user == "human":
        kw["human_gain"] = float(rng.uniform(0.0, 2.0)
                                 * (300.0 if task == "path" else 0.2))
        kw["human_delay"] = int(rng.integers(0, 8 if small else 50)) * T
    return kw


# --------------------------------------------------------------------------
# the hand-derived k_d boundary
# --------------------------------------------------------------------------
def _kappa(age, alpha):
    """Hand-derived rotation factor of the cone (see
    tests/test_symbolic_rotating_frame.py): the correction axis e_phi of a
    sample ``age`` ticks old, integrated over the application tick while
    the tool turns by ``alpha = c F T`` per tick,
    ``int_0^1 cos((age + 1 - s) alpha) ds``."""
    return (np.sin((age + 1) * alpha) - np.sin(age * alpha)) / alpha


@pytest.mark.parametrize("task", ["path", "rcm"])
def test_kd_boundary_closed_form(task):
    """Perfect user, no delays, N = 1: spectral radius crosses 1 at k_d*.

    Derived by hand from eqs. (8), (11) for a straight path / the cone:
    with the tool at error e and the force F along D,
    D_g = (1 - k_d) F t - k_d F s e n, and the normal part of eq. (8) is
    c (1 - c_tau) (D_g . f)(D_g . n) / |D_g|^2 = -c (1 - c_tau) F s e
    k_d / (1 - k_d) to first order.  So e[k+1] = (1 - T a kappa) e[k],
    a = c (1 - c_tau) F s k_d / (1 - k_d), with kappa = 1 for the path and,
    for the cone, kappa = sin(alpha)/alpha, alpha = c F T: the exact
    rotation exp(T [w]x) of the tool axis over the tick (left Jacobian of
    SO(3); the rotating error frame with age 0).  |1 - T a kappa| < 1 iff
    T a kappa < 2 iff k_d < G / (1 + G), G = 2 / (T c (1 - c_tau) F s
    kappa).  (Before the rotating error frame was modelled the cone used
    kappa = 1, the Euler step of the cone angle.)
    """
    rng = np.random.default_rng(4)
    for _ in range(20):
        c = rng.uniform(0.001, 0.01) if task == "path" else rng.uniform(1, 10)
        c_tau = rng.uniform(0.0, 0.9)
        F = rng.uniform(0.1, 5.0)
        T = rng.uniform(1e-3, 1e-2)
        s = PIXELS_PER_METRE if task == "path" else 1.0
        kappa = 1.0 if task == "path" else _kappa(0, c * F * T)
        G = 2.0 / (T * c * (1 - c_tau) * F * s * kappa)
        kstar = G / (1 + G)
        kd = kstar * np.array([1 - 1e-9, 1.0, 1 + 1e-9])
        pa = plant_arrays(task, "perfect", c=c, c_tau=c_tau, k_d=kd, force=F,
                          servo_period=T, error_scale=s)
        assert pa.A.shape == (3, 1, 1)
        rho = np.abs(np.linalg.eigvals(pa.A)).max(axis=-1)
        assert rho[0] < 1.0 < rho[2], (kstar, rho - 1)
        # at k_d* the pole is -1 up to rounding of the formula
        assert abs(rho[1] - 1.0) < 1e-10
        assert pa.A[1, 0, 0] == pytest.approx(-1.0, abs=1e-10)


def test_closed_form_pole_values():
    """Perfect user, no delays: the single pole is 1 - T a (hand formula)."""
    c, c_tau, F, T, s, kd = 0.004, 0.3, 2.0, 1 / 300, PIXELS_PER_METRE, 0.08
    a = c * (1 - c_tau) * F * s * kd / (1 - kd)
    sys = closed_loop("path", "perfect", c=c, c_tau=c_tau, k_d=kd, force=F,
                      servo_period=T, error_scale=s)
    assert sys.poles()[0] == pytest.approx(1 - T * a, rel=1e-14)
    # one servo tick of delay: z^2 - z + T a (hand-derived)
    sys = closed_loop("path", "perfect", c=c, c_tau=c_tau, k_d=kd, force=F,
                      servo_period=T, servo_delay=T, error_scale=s)
    assert _match(sys.poles(), np.roots([1, -1, T * a])) < 1e-12


def test_closed_form_pole_values_rcm_rotating_frame():
    """Cone, perfect user: no delay, pole 1 - T a kappa(0); one servo tick
    of delay, z^2 - z + T a kappa(1) (kappa of the hand derivation, age =
    d + L); with latency L = 2 and d = 3, z^6 - z^5 + T a kappa(5)."""
    c, c_tau, F, T, kd = 5.0, 0.2, 2.0, 1 / 300, 0.3
    a = c * (1 - c_tau) * F * kd / (1 - kd)
    alpha = c * F * T
    kw = dict(c=c, c_tau=c_tau, k_d=kd, force=F, servo_period=T)
    sys = closed_loop("rcm", "perfect", **kw)
    assert sys.poles()[0] == pytest.approx(1 - T * a * _kappa(0, alpha),
                                           rel=1e-14)
    sys = closed_loop("rcm", "perfect", servo_delay=T, **kw)
    ref = np.roots([1, -1, T * a * _kappa(1, alpha)])
    assert _match(sys.poles(), ref) < 1e-12
    # the old (non-rotating) model is measurably different here
    assert _match(sys.poles(), np.roots([1, -1, T * a])) > 1e-6
    sys = closed_loop("rcm", "perfect", servo_delay=3 * T,
                      sensor_latency=2 * T, **kw)
    ref = np.roots([1, -1, 0, 0, 0, 0, T * a * _kappa(5, alpha)])
    assert _match(sys.poles(), ref) < 1e-9


def test_path_plant_depends_on_c_only_through_a():
    """(c, c_tau) -> (2c, 1 - (1 - c_tau)/2) keeps the fixture loop gain a
    and doubles the turn per tick alpha = c F T.  Straight path: no
    rotating error frame, the perfect user's plant depends on a only, so it
    is unchanged (up to the rounding of a); cone: kappa(age) depends on
    alpha, so the plant changes."""
    base = dict(c_tau=0.4, k_d=0.3, force=1.5, servo_period=1 / 300,
                servo_delay=2 / 300, sensor_period=3 / 300,
                sensor_latency=3 / 300)
    for task, c in (("path", 0.004), ("rcm", 5.0)):
        pa1 = plant_arrays(task, "perfect", c=c, **base)
        kw2 = dict(base, c_tau=1 - (1 - base["c_tau"]) / 2)
        pa2 = plant_arrays(task, "perfect", c=2 * c, **kw2)
        diff = np.abs(pa1.A - pa2.A).max()
        if task == "path":
            assert diff < 1e-14
        else:  # kappa(age) depends on alpha, which doubled
            assert diff > 1e-6


# --------------------------------------------------------------------------
# feedback(fixture_loop, 1) == closed_loop
# --------------------------------------------------------------------------
@pytest.mark.parametrize("task,user", TASK_USERS)
def test_feedback_of_loop_is_closed_loop_paper_design(task, user):
    kw = paper_design(task, user)
    cl = closed_loop(task, user, **kw)
    L = fixture_loop(task, user, **kw)
    fb = control.feedback(L, 1)
    assert cl.dt == L.dt == fb.dt
    assert _match(fb.poles(), cl.poles()) < 1e-9
    # transfer functions agree (sign convention documented in plants.py)
    w = np.exp(1j * np.linspace(0.01, np.pi, 7))
    np.testing.assert_allclose(cl(w), fb(w), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("task,user", TASK_USERS)
def test_feedback_of_loop_is_closed_loop_random(task, user):
    rng = np.random.default_rng(sum(map(ord, task + user)))
    for _ in range(10):
        kw = _random_design(rng, task, user)
        cl = closed_loop(task, user, **kw)
        fb = control.feedback(fixture_loop(task, user, **kw), 1)
        np.testing.assert_allclose(fb.A, cl.A, rtol=0, atol=1e-14)
        w = np.exp(1j * np.array([0.05, 0.7, 2.9]))
        np.testing.assert_allclose(cl(w), fb(w), rtol=1e-9, atol=1e-12)
        # poles: compare characteristic polynomials (robust to the zero
        # eigenvalues of the deadbeat delay states)
        np.testing.assert_allclose(np.poly(fb.A), np.poly(cl.A), atol=1e-9)


@pytest.mark.parametrize("task,user", TASK_USERS)
def test_statespace_metadata(task, user):
    kw = paper_design(task, user)
    cl = closed_loop(task, user, **kw)
    L = fixture_loop(task, user, **kw)
    N = round(kw["sensor_period"] / kw["servo_period"])
    expected_dt = kw["sensor_period"] if N > 1 else kw["servo_period"]
    assert cl.dt == expected_dt and L.dt == expected_dt
    assert cl.input_labels == ["r"] and cl.output_labels == ["e_m"]
    assert L.input_labels == ["x"] and L.output_labels == ["-e_m"]
    pa = plant_arrays(task, user, **kw)
    assert isinstance(pa, PlantArrays)
    assert cl.state_labels == list(pa.state_names)
    assert pa.state_names[0] == "e"
    np.testing.assert_array_equal(cl.A, pa.A)


def test_loop_dc_sign_positive_integrator():
    """L(z) ~ T a kappa / (z - 1) near z = 1 for the perfect user (brief;
    kappa = kappa(d + L) the cone's rotation factor, 1 - 1.3e-5 here)."""
    kw = paper_design("rcm", "perfect")
    L = fixture_loop("rcm", "perfect", **kw)
    z = 1 + 1e-6
    c, F, kd, T = kw["c"], kw["force"], kw["k_d"], kw["servo_period"]
    a = c * (1 - kw["c_tau"]) * F * kd / (1 - kd)
    age = round(kw["servo_delay"] / T) + round(kw["sensor_latency"] / T)
    kappa = _kappa(age, c * F * T)
    assert complex(L(z)).real == pytest.approx(T * a * kappa / (z - 1),
                                               rel=1e-5)
    assert complex(L(z)).real > 0


def test_c_tau_one_removes_fixture_loop():
    """c_tau = 1: a = 0, so L(z) = 0 (brief)."""
    kw = paper_design("path", "human")
    kw["c_tau"] = 1.0
    pa = plant_arrays("path", "human", kind="loop", **kw)
    assert np.all(pa.B == 0)


def test_import_is_light():
    """`import symbolic` loads neither sympy nor python-control (brief)."""
    import subprocess
    import sys

    code = ("import sys, symbolic; "
            "print('sympy' in sys.modules, 'control' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_plant_arrays_is_frozen_and_cached_derivation():
    import dataclasses

    from symbolic.derive import linearise

    pa = plant_arrays("rcm", "perfect", **paper_design("rcm", "perfect"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        pa.dt = 1.0
    assert linearise("rcm", "perfect") is linearise("rcm", "perfect")


# --------------------------------------------------------------------------
# the operator's passive arm impedance (arm_* keywords)
# --------------------------------------------------------------------------
_ARM = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)  # van Beek 2015


def test_arm_closed_form_polynomial_is_the_determinant_of_A():
    # reference: det(w I - A) of the assembled A interpolated at the roots of
    # unity ("det"); the closed form's arm term is written out separately
    from models.params import paper_design
    from symbolic import characteristic_coefficients

    for hd, lat in ((0.15, 0.0), (0.0, 0.0), (1 / 300, 1 / 300)):
        p = dict(paper_design("rcm", "human"), human_delay=hd, sensor_latency=lat)
        cs = characteristic_coefficients("rcm", "human", **p, **_ARM, method="structure")
        cd = characteristic_coefficients("rcm", "human", **p, **_ARM, method="det")
        assert cs.shape == cd.shape and cs.size >= 4  # e[k-1], e[k-2] states
        np.testing.assert_allclose(cs, cd, rtol=0, atol=1e-12)
        plain = characteristic_coefficients("rcm", "human", **p, method="det")
        assert plain.size < cs.size or np.abs(plain - cs).max() > 1.0


def test_arm_loop_at_kd_zero_is_the_one_dimensional_recursion():
    # reference: analysis.full_model.arm_admittance_radius, the roots of the
    # arm's own recursion (independent code; at k_d = 0 and K_h = 0 the
    # fixture and operator terms vanish and only that loop is left)
    from analysis.full_model import arm_admittance_radius
    from models.params import paper_design
    from models.users import HumanModel
    from symbolic import closed_loop

    # (on the cone the linear model scales the arm's force by the rotating
    # frame's kappa(d) = 1 - 1.25e-5, which the 1-D recursion leaves out; the
    # path's model is lifted to the camera frame of N ticks: rho^N)
    for task, rel in (("rcm", 1e-4), ("path", 1e-9)):
        p = dict(paper_design(task, "human"), k_d=0.0, human_gain=0.0)
        N = round(p["sensor_period"] / p["servo_period"])
        rho = max(abs(closed_loop(task, "human", **p, **_ARM).poles()))
        ref = arm_admittance_radius(task, HumanModel().with_arm())
        assert rho == pytest.approx(ref ** N, rel=rel), task
    # without the arm the same loop is marginal (the integrator at z = 1)
    p = dict(paper_design("rcm", "human"), k_d=0.0, human_gain=0.0)
    assert max(abs(closed_loop("rcm", "human", **p).poles())) == pytest.approx(1.0)


def test_arm_keywords_in_the_analysis():
    from analysis import margins, stable_kd_intervals

    # the cone: no stable k_d with the arm (the arm's own loop); the path
    # keeps a boundary, moved by the arm
    assert stable_kd_intervals("rcm", "human", **_ARM).intervals == ()
    plain = stable_kd_intervals("path", "human").intervals[0][1]
    arm = stable_kd_intervals("path", "human", **_ARM).intervals[0][1]
    assert arm != plain and abs(arm / plain - 1) < 0.05
    m = margins("path", "human", **_ARM)
    assert m.stable and m.kd_max == pytest.approx(arm, abs=1e-9)


@pytest.mark.parametrize("kw, match", [
    (dict(user="perfect", arm_mass=0.5), "not allowed with user='perfect'"),
    (dict(arm_mass=-1.0), "arm_mass"),
    (dict(arm_stiffness=float("nan")), "arm_stiffness"),
    (dict(arm_mass=0.5, lever_arm=0.0), "lever_arm"),
    (dict(arm_damping=np.array([1.0, 2.0])), "arm_damping must be a scalar"),
])
def test_arm_bad_input(kw, match):
    from models.params import paper_design
    from symbolic import plant_arrays

    kw = dict(kw)
    user = kw.pop("user", "human")
    p = paper_design("rcm", user)
    with pytest.raises(ValueError, match=match):
        plant_arrays("rcm", user, **p, **kw)
