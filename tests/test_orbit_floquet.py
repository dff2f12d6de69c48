"""The simulator's own periodic orbit on the sine and the circle
(analysis.orbit_floquet), the simulator's convergence to it
(analysis.periodicity) and the frozen-curvature bounds of a curve that is
not periodic (analysis.curvature.frozen_curvature_bounds).

References: the simulator itself (models.simulate.simulate and the generic
fixture simulator), the closed-form frozen-curvature loop on a circle
(analysis.curvature), polynomials and geometric sequences.
"""

import math
import warnings

import numpy as np
import pytest

from analysis import orbit_floquet as of
from analysis.curvature import (curve_curvature, frozen_curvature_boundary,
                                frozen_curvature_bounds)
from analysis.periodicity import circle_convergence, periodicity_deviation
from analysis.validate import _record_derivative
from models.params import paper_design

PERFECT = paper_design("path", "perfect")
_PATH_KEYS = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
              "sensor_latency", "error_scale")


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


@pytest.mark.parametrize("user,kw", [
    ("perfect", {}),
    ("perfect", dict(servo_delay=3 / 300, sensor_latency=2 / 30, force=4.0)),
    ("perfect", dict(servo_period=2 / 300, servo_delay=2 / 300)),
    ("human", dict(human_delay=0.15)),
    ("human", dict(human_delay=0.25, sensor_latency=0.0, servo_delay=0.0)),
])
def test_frame_map_is_the_simulator(user, kw):
    """The frame map reproduces simulate()'s positions at every frame to
    rounding (the display operator with constant push, no tremor)."""
    from models.simulate import simulate
    from models.tasks import SinePath
    from models.users import HumanModel

    ex = {"human": HumanModel(push_variation=0, tremor=0)} if user == "human" else {}
    r = simulate("path", user, k_d=0.15, initial_error=1e-4, duration=1.5,
                 path=SinePath(end=0.5), progress=False, **ex, **kw)
    P = of.frame_map_run(of.SineGeometry(), user, 0.15, r.states.shape[0] - 1,
                         initial_error=1e-4, **kw)
    assert np.max(np.abs(r.states[:, :2] - P)) < 1e-15


def test_circle_orbit_against_closed_form():
    """On a circle the loop is constant in the frame that turns with the
    tool: the one-frame orbit's boundary equals the frozen-curvature closed
    form to its dropped second-order terms (measured 1.0e-5 at 20 mm, 8.6e-4
    at 3.55 mm, which grows as kappa^2); the shift along the circle is an
    exact multiplier 1 (the rotation symmetry)."""
    b = of.circle_orbit_boundary(0.02, "perfect")
    ref = frozen_curvature_boundary(50.0, "perfect", **PERFECT).kd_star
    assert abs(b.kd_star / ref - 1) < 5e-5
    assert b.log_rho_bracket[0] < 0 < b.log_rho_bracket[1]
    assert b.bracket[0] < b.kd_star < b.bracket[1]
    at = b.at_star
    assert abs(at.neutral - 1) < 1e-12 and at.neutral_residual < 1e-12
    assert abs(at.dq_dphase) < 1e-9
    assert abs(at.rho - 1) < 1e-6
    # the turn a frame is the speed's: psi = V N T / R to the offset's share
    V = PERFECT["c"] * PERFECT["force"]
    assert abs(at.q / (V * 10 / 300 / 0.02) - 1) < 1e-2


def test_deflation_removes_exactly_the_tangent_multiplier():
    """Sine, paper design at k_d 0.19: the deflated multipliers are those of
    the monodromy without the one at 1 (eigenvalues of Phi itself), and the
    orbit tangent is its eigenvector (residual at rounding)."""
    o = of.orbit_floquet(of.SineGeometry(), 0.19, "perfect")
    assert abs(o.neutral - 1) < 1e-10 and o.neutral_residual < 1e-10
    full = list(o.full_multipliers)
    i = int(np.argmin(np.abs(np.array(full) - 1.0)))
    rest = np.array(full[:i] + full[i + 1:])
    rest = rest[np.argsort(-np.abs(rest))]
    n = min(4, rest.size)
    assert np.allclose(np.abs(rest[:n]), np.abs(o.multipliers[:n]), rtol=1e-7, atol=1e-14)
    assert o.frames == 303 and abs(o.q - 1) < 1 / (2 * 303)
    assert o.residual < 1e-8


@pytest.fixture(scope="module")
def paper_sine_boundary():
    """The paper design's orbit boundary, computed once for the tests that
    read it (a few seconds of CPU each time)."""
    return of.sine_orbit_boundary("perfect")


@pytest.mark.slow
def test_sine_boundary_bracketed_and_near_straight(paper_sine_boundary):
    """Paper design: a sign change of ln rho brackets the boundary; it lies
    above the straight path's exact boundary (0.1917426) by less than the
    crest's frozen shift (0.195684, analysis.curvature)."""
    from analysis.stability import stable_kd_intervals

    b = paper_sine_boundary
    straight = stable_kd_intervals("path", "perfect").intervals[0][1]
    assert b.log_rho_bracket[0] < 0 < b.log_rho_bracket[1]
    assert straight < b.kd_star < 0.195684
    assert "not proved" in b.proved and "crossing" in b.proved


def test_newton_outcome_reused_only_for_the_same_inputs():
    """_Orbit._newton keeps its outcome by the exact inputs: a repeated
    call propagates nothing and returns the numbers of a fresh orbit object
    (bitwise, as new arrays), a failing one raises the same error again; a
    k_d one ulp away is computed afresh.  Circle, one frame: the orbit from
    the straight start, and from the centre (no closest point: nan)."""
    def orbit():
        o = of._Orbit(of.CircleGeometry(0.02), "perfect", {}, frames=1)
        o.props = 0
        prop = o._propagate

        def counted(*a):
            o.props += 1
            return prop(*a)

        o._propagate = counted
        return o

    o, fresh = orbit(), orbit()
    X0 = o.m.initial(0.0)
    q = o.q0
    first = o._newton(0.15, X0, q)
    n1 = o.props
    again = o._newton(0.15, X0, q)
    ref = fresh._newton(0.15, X0, q)
    assert n1 >= 1 and o.props == n1
    for a, b, r in zip((first[0],) + first[3], (again[0],) + again[3], (ref[0],) + ref[3]):
        assert a.tobytes() == b.tobytes() == r.tobytes() and a is not b
    assert first[1:3] == again[1:3] == ref[1:3]
    again[0][:] = 0.0                              # the caller's copy, not the kept one
    assert o._newton(0.15, X0, q)[0].tobytes() == first[0].tobytes()
    o._newton(math.nextafter(0.15, 1.0), X0, q)
    assert o.props > n1
    centre = np.zeros_like(X0)
    with pytest.raises(ArithmeticError, match="no periodic orbit") as e1:
        o._newton(0.15, centre, q)
    n2 = o.props
    with pytest.raises(ArithmeticError, match="no periodic orbit") as e2:
        o._newton(0.15, centre, q)
    assert o.props == n2 and str(e1.value) == str(e2.value)


def test_bad_input():
    with pytest.raises(ValueError, match="k_d"):
        of.orbit_floquet(of.SineGeometry(), 1.5)
    with pytest.raises(ValueError, match="user"):
        of.orbit_floquet(of.SineGeometry(), 0.1, "robot")
    with pytest.raises(TypeError, match="bogus"):
        of.orbit_floquet(of.SineGeometry(), 0.1, bogus=1.0)
    with pytest.raises(ValueError, match="servo_delay"):
        of.orbit_floquet(of.SineGeometry(), 0.1, servo_delay=0.5 / 300)


def test_record_derivative_exact_on_polynomials():
    """Order 6 inside (exact on degree 6), order 4 and 2 towards the ends."""
    k = np.arange(40.0)
    f = 0.3 * k ** 6 - 2 * k ** 5 + k ** 3 - 7 * k
    df = 1.8 * k ** 5 - 10 * k ** 4 + 3 * k ** 2 - 7
    d = _record_derivative(f[:, None])[:, 0]
    assert np.allclose(d[3:-3], df[3:-3], rtol=1e-12, atol=1e-6)
    g = k ** 4 - k
    assert np.allclose(_record_derivative(g)[2:-2], 4 * k[2:-2] ** 3 - 1, rtol=1e-12)
    h = k ** 2
    assert np.allclose(_record_derivative(h)[1:-1], 2 * k[1:-1], rtol=1e-12)


def test_periodicity_deviation_on_closed_forms():
    """e_j = A sin(pi j / P) (e(j + P) = -e(j), P = 37.3 frames, 'along'
    advancing half a wavelength every P frames) plus a perturbation rho^j
    cos(0.4 j): converges with rate ln(rho)/dt when rho < 1; not when the
    perturbation's modulus is 1 (a torus) or grows."""
    P, lam, dt = 37.3, 0.07, 1 / 30
    j = np.arange(3000.0)
    along = j / P * lam / 2
    base = 4e-4 * np.sin(np.pi * j / P)
    for rho, conv in ((0.995, True), (1.0, False), (1.001, False)):
        e = base + 1e-5 * rho ** j * np.cos(0.4 * j)
        ok, Pm, first, last, rate = periodicity_deviation(e, along, lam, dt)
        assert ok is conv
        assert abs(Pm - P) < 1e-9
        if rho != 1.0:
            assert abs(rate - math.log(rho) / dt) < 0.02 * abs(math.log(rho) / dt)


@pytest.mark.slow
def test_circle_generic_simulator_agrees_with_orbit():
    """The generic fixture simulator on a 10 mm circle converges 0.5 % below
    the orbit's boundary, at the orbit's Floquet rate (measured -0.08369 /s
    against -0.08372 /s) and to its steady offset (-1.1512e-5 against
    -1.1513e-5 m), and does not 0.5 % above."""
    kw = {k: PERFECT[k] for k in _PATH_KEYS}
    b = of.circle_orbit_boundary(0.01, "perfect")
    lo = of.orbit_floquet(of.CircleGeometry(0.01), b.kd_star * 0.995, "perfect")
    ok, rate, e_end = circle_convergence(0.01, b.kd_star * 0.995, duration=120.0, **kw)
    assert ok and abs(rate / lo.exponent - 1) < 0.01
    assert abs(e_end / lo.offset[0] - 1) < 1e-3
    ok_hi, _, _ = circle_convergence(0.01, b.kd_star * 1.005, duration=120.0, **kw)
    assert not ok_hi


@pytest.mark.slow
def test_sine_simulator_settles_on_orbit_below_not_above(paper_sine_boundary):
    """The simulator itself (nothing of the orbit model in the verdict) on
    two sine cases: it settles on its periodic orbit at 0.995 k_d* and not at
    1.005 k_d* (paper design; c_tau 0.3, 4 N, two frames of latency, where a
    bounded oscillation about the unstable orbit takes over above)."""
    from analysis.periodicity import periodicity_bracket
    from analysis.validate import ValidationCase

    cases = [ValidationCase.make("path", "perfect"),
             ValidationCase.make("path", "perfect", force=4.0, sensor_latency=2 / 30,
                                 c_tau=0.3)]
    from analysis.orbit_search import _sine_search

    kf, rates = [], []
    for i, c in enumerate(cases):
        d = c.design()
        kw = {k: d[k] for k in _PATH_KEYS}
        if i == 0:  # the paper design: the shared boundary (the same call)
            assert kw == {k: PERFECT[k] for k in _PATH_KEYS}
            b = paper_sine_boundary
            rate = of.orbit_floquet(of.SineGeometry(), b.kd_star * 0.995, "perfect",
                                    **kw).exponent
        else:
            # sine_orbit_boundary's search on its own orbit object (the same
            # boundary, bitwise), whose orbit is then continued down to 0.995
            # k_d* for the lower run's rate: 5 propagations, against 138 for
            # orbit_floquet's fresh start there (-0.0527741091 against
            # -0.0527741091 /s, 7e-10 apart; the rate only sets the runs'
            # horizon, 6496 frames from either)
            geom = of.SineGeometry()
            b, orb = _sine_search(geom, "perfect", dict(kw), of._Orbit(geom, "perfect", kw))
            rate = orb.solve(b.kd_star * 0.995).exponent
        kf.append(b.kd_star)
        rates.append(rate)
    out = periodicity_bracket(cases, kf, rate_ref=rates)
    for lo, hi in out:
        assert lo.converges and not hi.converges


def test_frozen_bounds_circle_and_spline():
    """A circle given as a Curve: every sample's curvature is 1/R, and the
    bound is the frozen boundary there; a waypoint spline: the curvature from
    sympy equals scipy's spline derivatives at the knots, and the natural
    ends (curvature 0) set the bound to the straight path's."""
    import sympy as sp
    from scipy.interpolate import CubicSpline

    from models.fixtures import Curve

    t = sp.Symbol("t")
    R = 0.01
    cc = Curve([R * sp.cos(t / R), R * sp.sin(t / R)], t, (0.0, 0.03))
    _s, k = curve_curvature(cc, 9)
    assert np.allclose(k, 1 / R, rtol=1e-12)
    b = frozen_curvature_bounds(cc, "perfect", samples=3, **PERFECT)
    ref = frozen_curvature_boundary(1 / R, "perfect", **PERFECT).kd_star
    assert abs(b.kd_bound - ref) < 1e-12 and abs(b.kd_largest - ref) < 1e-12
    assert "not a proof" in b.assumptions
    pts = np.array([[0, 0], [0.01, 0.004], [0.02, 0.0], [0.03, -0.006]])
    sp_c = Curve.from_waypoints(pts)
    s, k = curve_curvature(sp_c, 5)
    h = np.hypot(*np.diff(pts, axis=0).T)
    knots = np.concatenate([[0.0], np.cumsum(h)])
    cx = CubicSpline(knots, pts[:, 0], bc_type="natural")
    cy = CubicSpline(knots, pts[:, 1], bc_type="natural")
    kk = (cx(knots, 1) * cy(knots, 2) - cy(knots, 1) * cx(knots, 2)) / np.hypot(
        cx(knots, 1), cy(knots, 1)) ** 3
    at = np.interp(knots[1:-1], s, k)
    assert np.allclose(at, kk[1:-1], rtol=1e-6, atol=1e-9)
    bs = frozen_curvature_bounds(sp_c, "perfect", samples=5, max_boundaries=3, **PERFECT)
    assert bs.kd_bound == pytest.approx(bs.kd_straight, rel=1e-9)
    assert bs.kd_largest > bs.kd_bound
    with pytest.raises(ValueError, match="samples"):
        curve_curvature(sp_c, 2)


@pytest.mark.slow
def test_sine_periodicity_cli_bad_input(tmp_path):
    """Bad options exit 2 with one line naming them, before any work (the
    first as a new interpreter, the program's only such test; the others'
    main() in this process, tests/_programs.py)."""
    from _programs import run_program

    for i, (argv, name) in enumerate(((["--rel", "0.5"], "--rel"),
                                      (["--csv", str(tmp_path / "missing.csv")], "--csv"),
                                      (["--max-frames", "5"], "--max-frames"),
                                      (["--cases", "full", "--match", "no such case"],
                                       "--match"))):
        p = run_program("sine_periodicity.py", *argv, "--out", str(tmp_path / "o"),
                        process=i == 0, timeout=120)
        assert p.returncode == 2, (argv, p.stderr)
        assert name in p.stderr and "Traceback" not in p.stderr
