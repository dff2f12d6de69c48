"""Tests of the fixture interface and built-ins (models/fixtures, issue 14),
stage 1: geometry and the generic simulator on straight / at-rest references.

References (none produced by the code under test):
- the closest points against closed forms (line: projection; plane:
  ``(p - a) . n``; circle: ``R - |p - c|``, ``atan2``; sphere:
  ``|p - c| - R``) and against the paper's bracketed search
  (``models.tasks.SinePath.closest``, an independent algorithm), and a spline
  through waypoints on a circle against the circle's closed form;
- the generic simulator against the existing simulator of the paper's two
  tasks (``models.simulate.simulate``: the straight path and the cone with
  the exact rotation), an independent implementation of the same law;
- the straight line's loop at small error against the linear recursion of
  the canonical model written out here;
- the plane's and the point's loops against the line's: the law's velocity
  toward the reference is ``c (1 - c_tau) F g u / (1 + g^2 |u|^2)``
  (eq. 11 with a push orthogonal to the error), so an error along any
  direction evolves as the line's scalar error of the same size (m decoupled
  copies), exactly.
"""

import math

import numpy as np
import pytest
import sympy as sp

from models.fixtures import (
    Circle,
    Cone,
    Curve,
    Fixture,
    Line,
    ManifoldFixture,
    P,
    Plane,
    Point,
    SinePath,
    Sphere,
    Tube,
    resolve_fixture,
    simulate_fixture,
    twist,
)
from models.fixtures.registry import parse_fixture_params
from models.params import paper_design
from models.simulate import simulate


# a user's own fixture, defined in this module (not in vfstab)
class Parabola(Fixture):
    """``y = a x^2`` in the plane, written as sympy expressions."""

    name = "parabola"
    n = 1
    m = 1

    def __init__(self, a=5.0):
        s = sp.Symbol("s", real=True)
        self.params = (s,)
        self.reference = sp.Matrix([s, a * s ** 2])
        t = sp.Matrix([1, 2 * a * s]) / sp.sqrt(1 + 4 * a ** 2 * s ** 2)
        self.D_expr = twist(t)
        self.u_expr = twist(self.reference - P[:2, :])
        self.push_expr = twist(t)
        self.N_expr = twist(sp.Matrix([-t[1], t[0]]))

    def guess(self, w):
        return [w[0]]


# ---------------------------------------------------------------- geometry
def test_line_and_plane_closed_forms():
    rng = np.random.default_rng(1)
    d = np.array([0.6, 0.8, 0.0])
    line = Line((0.01, 0.0, 0.02), d)
    nrm = np.array([1.0, 2.0, 2.0]) / 3
    plane = Plane((0.0, 0.01, 0.0), nrm)
    for _ in range(5):
        p = rng.normal(size=3) * 0.01
        w = p - line.point
        st = line.closest(p)
        assert st.s[0] == pytest.approx(w @ d, abs=1e-15)
        # |e| is the distance to the line, and p = r(s) + N e
        assert np.linalg.norm(st.error) == pytest.approx(np.linalg.norm(w - (w @ d) * d),
                                                         rel=1e-12)
        assert np.allclose(st.point + st.N[:3] @ st.error, p, atol=1e-15)
        assert plane.closest(p).error[0] == pytest.approx((p - plane.point) @ nrm, abs=1e-15)
    assert (line.n, line.m, plane.n, plane.m) == (1, 2, 2, 1)


def test_circle_generic_newton_matches_closed_form():
    circ = Circle(radius=0.02, center=(0.001, -0.002))
    generic = ManifoldFixture(circ.reference, circ.params, name="circle-newton")
    rng = np.random.default_rng(2)
    for _ in range(8):
        ang, rad = rng.uniform(-3, 3), 0.02 + rng.uniform(-0.004, 0.004)
        p = np.array([0.001 + rad * math.cos(ang), -0.002 + rad * math.sin(ang), 0.0])
        st = circ.closest(p)
        assert st.s[0] == pytest.approx(ang, abs=1e-14)
        assert st.error[0] == pytest.approx(0.02 - rad, abs=1e-15)   # inside: e > 0
        s_newton = generic.closest_parameter(p, [0, 0, 1.0], guess=[ang + 0.3])
        assert s_newton[0] == pytest.approx(ang, abs=1e-12)


def test_sine_path_generic_newton_matches_paper_search():
    fx = SinePath()
    geo = fx.geometry
    rng = np.random.default_rng(3)
    for _ in range(10):
        x = rng.uniform(0.0, 0.07)
        y = geo.amplitude * math.sin(geo.wavenumber * x) + rng.uniform(-2e-3, 2e-3)
        ref = geo.closest(x, y)
        st = fx.closest([x, y])
        assert st.error[0] == ref.error          # the paper's own search, same numbers
        assert fx.newton_parameter([x, y])[0] == pytest.approx(float(ref.s), abs=1e-12)
        assert np.allclose(st.push[:2], [ref.tx, ref.ty], atol=1e-15)


@pytest.mark.slow
def test_spline_through_circle_waypoints():
    ang = np.linspace(0.0, math.pi, 41)
    pts = 0.02 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    spl = Curve.from_waypoints(pts)
    for a in (0.5, 1.3, 2.2):
        for rad in (0.019, 0.021):
            st = spl.closest([rad * math.cos(a), rad * math.sin(a)])
            # traversed counter-clockwise: left normal inward, e = R - |p| (closed form)
            assert st.error[0] == pytest.approx(0.02 - rad, abs=2e-7)


def test_numeric_source_is_sympys_lambdify():
    """Fixture.numeric prints each shared subexpression once
    (models.fixtures.base._lambdifier); reference: the source that
    ``sympy.lambdify(args, expr, "numpy")`` writes for the same expressions,
    character for character (the argument dummies renamed in order): a
    spline's functions (its Piecewise shared by D, push, N and the
    gradient), a top-level Float (the printer keeps its zeros there, not
    nested) and an ``implemented_function``."""
    import inspect
    import re

    from sympy.utilities.lambdify import implemented_function

    from models.fixtures.base import Z, _lambdifier

    def src(f):
        seen = {}
        return re.sub(r"_Dummy_\d+", lambda m: seen.setdefault(m.group(0), f"_D{len(seen)}"),
                      inspect.getsource(f))

    spl = Curve.from_waypoints([[0, 0], [0.01, 0.005], [0.02, 0.0]])
    s = spl.params[0]
    args = (list(P), list(Z), [s])
    # the fixture's own functions (one printer for all seven)
    num = spl.numeric()
    for key, e in (("D", spl.D_expr), ("push", spl.push_expr), ("N", spl.N_expr)):
        assert src(num[key]) == src(sp.lambdify(args, e, "numpy"))
    sq = implemented_function("sq", lambda v: v * v)
    lam = _lambdifier()
    for e in (sp.Float(0.5), sp.Matrix([sp.Float(0.5), s]), sp.Matrix([sq(s) + sp.Float(0.25)])):
        assert src(lam(args, e)) == src(sp.lambdify(args, e, "numpy"))


def test_sphere_point_tube_frames():
    sph = Sphere(radius=0.05, center=(0.0, 0.0, 0.01))
    st = sph.closest([0.03, 0.02, 0.04])
    dist = math.sqrt(0.03 ** 2 + 0.02 ** 2 + 0.03 ** 2)
    assert st.error[0] == pytest.approx(dist - 0.05, abs=1e-15)
    assert np.linalg.matrix_rank(st.D) == 2 and np.allclose(st.D.T @ st.N, 0, atol=1e-15)
    pt = Point((0.0, 0.01, 0.0))
    assert np.allclose(pt.closest([0.001, 0.01, -0.002]).error, [0.001, 0.0, -0.002])
    s = sp.Symbol("s")
    helix = Tube([0.02 * sp.cos(s), 0.02 * sp.sin(s), 0.01 * s], s, (0.0, 6.0))
    st0 = helix.closest(helix.closest([0.02, 0.0, 0.0]).point)
    for s0 in (0.4, 2.5):
        base = helix.closest(np.asarray(helix.numeric()["point"]([0] * 3, [0, 0, 1], [s0]),
                                        dtype=float).ravel(), guess=[s0])
        N = base.N[:3]
        assert np.allclose(N.T @ N, np.eye(2), atol=1e-14)
        assert np.allclose(N.T @ base.push[:3], 0, atol=1e-14)
        e = np.array([1e-3, -5e-4])
        st = helix.closest(base.point + N @ e, guess=[s0 + 0.05])
        assert st.s[0] == pytest.approx(s0, abs=1e-12)   # within the 25 mm radius of curvature
        assert np.allclose(st.error, e, atol=1e-14)
    assert st0.error == pytest.approx(np.zeros(2), abs=1e-15)


def test_cone_matches_tasks():
    cone = Cone()
    from models.tasks import tool_axis
    for e0 in (-0.03, 0.0, 0.02):
        q = cone.geometry.initial_joints(e0, azimuth=0.7)
        z = np.asarray(tool_axis(q[3], q[4]), dtype=float)
        st = cone.closest(np.zeros(3), z)
        assert st.error[0] == pytest.approx(e0, abs=1e-14)
        u_ref = cone.geometry.error_vector(*z)
        assert np.allclose(st.u[3:], np.ravel(u_ref), atol=1e-15)
        assert st.u[3:] @ st.N[3:, 0] == pytest.approx(-math.sin(e0), abs=1e-14)


# ------------------------------------------------------------- the registry
def test_resolve_names_params_and_user_module():
    assert isinstance(resolve_fixture("rcm"), Cone)
    assert isinstance(resolve_fixture("path"), SinePath)
    assert resolve_fixture("circle", parse_fixture_params(["radius=0.03"])).radius == 0.03
    fx = resolve_fixture(f"{__name__}:Parabola", {"a": 2.0})
    assert isinstance(fx, Parabola)
    with pytest.raises(ValueError, match="task='banana'"):
        resolve_fixture("banana")
    with pytest.raises(ValueError, match="radius=-1"):
        resolve_fixture("circle", {"radius": -1.0})
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_fixture_params(["radius"])
    with pytest.raises(ValueError, match="cannot import"):
        resolve_fixture("no_such_module_xyz:Thing")


# --------------------------------------------------- the generic simulator
def test_line_run_equals_paper_simulator():
    ref = simulate("path", "perfect", path="line", canonical=True, duration=1.0,
                   initial_error=1e-4)
    run = simulate_fixture(Line(), duration=1.0, initial_error=[1e-4])
    n = len(run.time)
    assert np.allclose(run.time, ref.time[:n], rtol=0, atol=1e-12)
    assert np.max(np.abs(run.error[:, 0] - np.ravel(ref.errors)[:n])) < 1e-12 * 1e-4


def test_cone_run_equals_paper_simulator():
    ref = simulate("rcm", "perfect", joint_hold="twist", duration=0.5, initial_error=0.05)
    run = simulate_fixture(Cone(), duration=0.5, initial_error=[0.05])
    n = len(run.time)
    assert n == len(ref.time)
    assert np.max(np.abs(run.error[:, 0] - np.ravel(ref.errors))) < 1e-12


def _linear_line_loop(kw, e0, n_frames):
    """The canonical linear recursion, frame samples: e[k+1] = e[k] - a e_f,
    a = T c (1 - c_tau) F g s, e_f the frame (k - d)//N - L (zero before)."""
    T = kw["servo_period"]
    d = round(kw["servo_delay"] / T)
    N = round(kw["sensor_period"] / T)
    L = round(kw["sensor_latency"] / kw["sensor_period"])
    g = kw["k_d"] / (1 - kw["k_d"])
    a = T * kw["c"] * (1 - kw["c_tau"]) * kw["force"] * g * kw["error_scale"]
    e = np.empty(n_frames * N + 1)
    e[0] = e0
    for k in range(n_frames * N):
        j = (k - d) // N - L if k >= d else -1
        e[k + 1] = e[k] - (a * e[j * N] if j >= 0 else 0.0)
    return e[::N]


def test_line_small_error_is_the_linear_loop():
    kw = paper_design("path", "perfect")
    run = simulate_fixture(Line(), duration=1.0, initial_error=[1e-8])
    lin = _linear_line_loop(kw, 1e-8, len(run.time) - 1)
    # relative nonlinearity (g s e)^2 ~ 1.7e-10 at e = 1e-8
    assert np.max(np.abs(run.error[:, 0] - lin)) < 1e-8 * 1e-8


@pytest.mark.parametrize("fixture, e0", [
    (Plane(normal=(0.0, 0.6, 0.8)), [2e-4]),
    (Point((0.0, 0.0, 0.01)), [1.2e-4, -0.9e-4, 0.8e-4]),
    (Tube([sp.Symbol("s"), 0 * sp.Symbol("s"), 0 * sp.Symbol("s")], sp.Symbol("s"),
          (0.0, 1.0)), [1.6e-4, -1.2e-4]),
])
def test_decoupled_copies_of_the_line_loop(fixture, e0):
    e0 = np.asarray(e0)
    size = float(np.linalg.norm(e0))
    line = simulate_fixture(Line(), duration=0.6, initial_error=[size])
    run = simulate_fixture(fixture, duration=0.6, initial_error=e0)
    assert run.error.shape == (len(line.time), fixture.m)
    expect = line.error[:, :1] * (e0 / size)[None, :]
    assert np.max(np.abs(run.error - expect)) < 1e-12 * size


def test_user_fixture_runs_in_the_simulator():
    fx = resolve_fixture(f"{__name__}:Parabola", {"a": 5.0})
    run = simulate_fixture(fx, duration=0.5, initial_error=[2e-4])
    assert not run.diverged
    # independent check of the recorded error: the distance to the parabola
    # by a dense sampling of the curve
    # refined by scipy's bounded scalar minimiser
    from scipy.optimize import minimize_scalar

    x = np.linspace(-0.05, 0.1, 30001)
    for p, e in zip(run.position[::5], run.error[::5, 0]):
        i = int(np.argmin(np.hypot(x - p[0], 5.0 * x ** 2 - p[1])))
        res = minimize_scalar(lambda t: math.hypot(t - p[0], 5.0 * t ** 2 - p[1]),
                              bounds=(x[i - 1], x[i + 1]), method="bounded",
                              options={"xatol": 1e-13})
        assert abs(e) == pytest.approx(res.fun, abs=1e-12)
    assert abs(run.error[-1, 0]) < 0.2 * 2e-4   # the autonomous path design is stable


def test_simulate_fixture_bad_input():
    with pytest.raises(ValueError, match="fixture="):
        simulate_fixture("line", duration=1.0)
    with pytest.raises(ValueError, match="duration="):
        simulate_fixture(Line(), duration=-1.0)
    with pytest.raises(ValueError, match="servo_delay="):
        simulate_fixture(Line(), duration=1.0, servo_delay=0.001)
    with pytest.raises(ValueError, match="initial_error="):
        simulate_fixture(Line(), duration=1.0, initial_error=[1e-4, 0.0])



def test_sine_run_equals_paper_simulator():
    for k_d in (0.055, 0.2):
        ref = simulate("path", "perfect", duration=1.0, initial_error=1e-4, k_d=k_d)
        run = simulate_fixture(SinePath(), duration=1.0, initial_error=[1e-4], k_d=k_d)
        assert len(run.time) == len(ref.time)
        assert np.max(np.abs(run.error[:, 0] - np.ravel(ref.errors))) < 1e-13 * 1e-4


def test_circle_steady_state_is_a_rotating_fixed_point():
    """On a circle the loop is constant in the frame that turns with the
    tool: the frame samples settle on ``p_j = Rot(j dphi) p_0``.  The fixed
    point solved here independently (2 equations in the radius rho and the
    frame's turn dphi: one frame's displacement, N - d ticks of the command
    of frame j - L and d of frame j - L - 1, equals Rot(dphi) p_0 - p_0),
    against the simulator's settled error R - rho."""
    from scipy.optimize import fsolve

    from models import fixture_velocity

    R = 0.02
    kw = paper_design("path", "perfect")
    T = kw["servo_period"]
    d = round(kw["servo_delay"] / T)
    N = round(kw["sensor_period"] / T)
    L = round(kw["sensor_latency"] / kw["sensor_period"])

    def rot(a):
        return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])

    def resid(x):
        rho, dphi = x
        D = np.array([0.0, 1.0])          # tangent at angle 0
        u = kw["error_scale"] * np.array([R - rho, 0.0])
        v0 = fixture_velocity(kw["force"] * D, D, u, c=kw["c"], c_tau=kw["c_tau"],
                              k_d=kw["k_d"])
        p0 = np.array([rho, 0.0])
        step = T * ((N - d) * rot(-L * dphi) @ v0 + d * rot(-(L + 1) * dphi) @ v0)
        return rot(dphi) @ p0 - p0 - step

    rho, dphi = fsolve(resid, [R, kw["c"] * kw["force"] * N * T / R], xtol=1e-13)
    run = simulate_fixture(Circle(radius=R), duration=3.0, initial_error=[1e-4])
    settled = run.error[-20:, 0]
    assert np.ptp(settled) < 1e-15          # constant in the turning frame
    assert settled[-1] == pytest.approx(R - rho, rel=1e-9, abs=1e-16)
    ds = np.diff(run.s[-20:, 0])
    assert np.allclose(ds, dphi, rtol=1e-9)
