"""Issue 14, "everything downstream accepts a fixture": a fixture as the task of
the plants, the exact stable sets, the margins, the root locus, the LMI
certificates, recommend_kd, the gain maps and the Monte Carlo sweeps.

References (none produced by the code under test):

* the closed form of the straight loop of the paper's path design (perfect
  user, one servo tick of delay, a 10-tick camera frame, one frame of
  latency): the frame polynomial ``z^3 - z^2 + T a (K_1 z + K_2)`` with
  ``K_1 = 9``, ``K_2 = 1`` (``T a = T c (1 - c_tau) F s g``), its roots by
  ``numpy.roots`` and the boundary by brentq on the largest modulus; the
  line, the plane, the point (three decoupled copies) and the frozen sine
  path have this loop;
* the circle (and the sphere, moving along its equator) in the frame that
  turns with the tool: the same polynomial with ``K_1 = sum_{i<9}
  kappa(11 + i)``, ``K_2 = kappa(20)``, ``kappa(A) = (sin((A+1) alpha) -
  sin(A alpha)) / alpha`` and ``alpha = c F T / R`` (the turn per tick);
* the cone: ``g* = 1 / (T a_1 kappa(1))`` (one tick of delay, the closed
  form in ``analysis.stable_kd_intervals``' docstring);
* the phase margin of ``L(z) = T a (9 z + 1) / (z^3 - z^2)`` on a dense
  frequency grid refined by brentq (numpy only);
* for the operator loop and the other analyses: the paper's own route
  (``task="path"`` / ``"rcm"``, the derivation of ``symbolic.derive``),
  independent of the generic derivation (``symbolic.fixture_derive``).
"""

import math
import warnings

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

import analysis
from models.fixtures import Circle, Cone, Line, Plane, Point, SinePath, Sphere, Tube
from models.params import paper_design
from symbolic import characteristic_coefficients, plant_arrays

PATH = paper_design("path", "perfect")
T, C, CT, F, S = (PATH[k] for k in ("servo_period", "c", "c_tau", "force", "error_scale"))
UNIT = T * C * (1 - CT) * F * S  # T a per unit g


def _radius(Ta, K1, K2):
    return float(np.max(np.abs(np.roots([1.0, -1.0, Ta * K1, Ta * K2]))))


def _radii(Ta, K1, K2):
    """:func:`_radius` at each of the positive ``Ta``: the eigenvalues of the
    companion matrices np.roots builds (its ``-p[1:] / p[0]`` first row and
    ones below the diagonal; no zero coefficient to strip), in one batched
    eigvals call, bitwise the same (checked on the 4001 grid points of the
    line, both circles and the sphere): 0.2 s of np.roots calls each, one
    of them at import, which every worker pays while collecting."""
    A = np.zeros(Ta.shape + (3, 3))
    A[..., 1, 0] = A[..., 2, 1] = 1.0
    A[..., 0, :] = -np.stack([np.full_like(Ta, -1.0), Ta * K1, Ta * K2], axis=-1) / 1.0
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


def _kd_star(K1, K2):
    gs = np.linspace(1e-4, 2.0, 4001)
    r = _radii(UNIT * gs, K1, K2)
    i = int(np.argmax(r >= 1.0))
    g = brentq(lambda x: _radius(UNIT * x, K1, K2) - 1.0, gs[i - 1], gs[i], xtol=1e-16)
    return g / (1.0 + g)


def _circle_K(R):
    al = C * F * T / R

    def kappa(A):
        return (math.sin((A + 1) * al) - math.sin(A * al)) / al
    return sum(kappa(11 + i) for i in range(9)), kappa(20)


def _phase_margin_deg(g):
    """Phase margin of T a (9 z + 1) / (z^3 - z^2) at g (numpy only)."""
    dt = PATH["sensor_period"]
    Ta = UNIT * g

    def L(w):
        z = np.exp(1j * w * dt)
        return Ta * (9 * z + 1) / (z ** 3 - z ** 2)
    w = np.linspace(1e-3, math.pi / dt, 20001)
    mag = np.abs(L(w)) - 1.0
    i = int(np.argmax(mag < 0))
    wc = brentq(lambda x: abs(L(x)) - 1.0, w[i - 1], w[i], xtol=1e-14)
    return 180.0 + math.degrees(np.angle(L(wc)))


KD_LINE = _kd_star(9.0, 1.0)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


# ------------------------------------------------------------ closed forms
@pytest.mark.parametrize("fixture", [Line(), Plane(), Point(), SinePath()],
                         ids=lambda f: f.name)
def test_straight_fixtures_stable_set_and_margins_against_the_frame_polynomial(fixture):
    st = analysis.stable_kd_intervals(fixture, "perfect")
    assert st.certified and st.method == "d-decomposition"
    assert len(st.intervals) == 1 and st.intervals[0][0] == 0.0
    assert st.intervals[0][1] == pytest.approx(KD_LINE, abs=1e-9)
    k_d = 0.05
    m = analysis.margins(fixture, "perfect", k_d=k_d)
    g, g_star = k_d / (1 - k_d), KD_LINE / (1 - KD_LINE)
    assert m.stable and m.verified
    assert m.gain_margin == pytest.approx(g_star / g, rel=1e-8)
    assert m.phase_margin_deg == pytest.approx(_phase_margin_deg(g), abs=1e-6)


@pytest.mark.parametrize("radius", [0.02, 0.005])
def test_circle_in_the_turning_frame(radius):
    K1, K2 = _circle_K(radius)
    ref = _kd_star(K1, K2)
    st = analysis.stable_kd_intervals(Circle(radius=radius), "perfect")
    assert st.certified and st.intervals[0][1] == pytest.approx(ref, abs=1e-9)
    # the turning frame matters: farther from the line than the tolerance
    assert abs(ref - KD_LINE) > 1e-6
    m = analysis.margins(Circle(radius=radius), "perfect", k_d=0.05)
    assert m.gain_margin == pytest.approx((ref / (1 - ref)) / (0.05 / 0.95), rel=1e-8)
    # the structure closed form of the characteristic polynomial, with the
    # fixture's factors, against the eigenvalues of its plant
    kw = {k: v for k, v in PATH.items() if k not in ("human_gain", "human_delay")}
    kw["k_d"] = 0.1
    p = characteristic_coefficients(Circle(radius=radius), "perfect", method="structure", **kw)
    lam = np.linalg.eigvals(plant_arrays(Circle(radius=radius), "perfect", **kw).A)
    assert np.max(np.abs(np.poly(lam) - p)) < 1e-12


@pytest.mark.slow
def test_sphere_moves_along_a_circle_of_its_radius():
    # derivation ~8 s: the sphere's loop is the circle's of radius R
    K1, K2 = _circle_K(0.05)
    st = analysis.stable_kd_intervals(Sphere(radius=0.05), "perfect")
    assert st.intervals[0][1] == pytest.approx(_kd_star(K1, K2), abs=1e-9)
    m = analysis.margins(Sphere(radius=0.05), "perfect", k_d=0.05)
    assert m.stable and m.verified


def test_cone_fixture_against_the_closed_form():
    kc = paper_design("rcm", "perfect")
    al = kc["c"] * kc["force"] * kc["servo_period"]
    a1 = kc["servo_period"] * kc["c"] * (1 - kc["c_tau"]) * kc["force"] * kc["error_scale"]
    g_star = 1.0 / (a1 * (math.sin(2 * al) - math.sin(al)) / al)
    st = analysis.stable_kd_intervals(Cone(), "perfect")
    assert st.intervals[0][1] == pytest.approx(g_star / (1 + g_star), abs=1e-9)
    m = analysis.margins(Cone(), "perfect", k_d=0.5, python_control=False)
    assert m.gain_margin == pytest.approx(g_star, rel=1e-8)  # g = 1 at k_d = 0.5


# --------------------------------------------- against the paper's own route
@pytest.mark.parametrize("task,fixture", [("path", Line()), ("rcm", Cone())],
                         ids=["line-path", "cone-rcm"])
def test_operator_loop_equals_the_paper_route(task, fixture):
    a = analysis.stable_kd_intervals(task, "human")
    b = analysis.stable_kd_intervals(fixture, "human")
    assert len(a.intervals) == len(b.intervals)
    for (lo1, hi1), (lo2, hi2) in zip(a.intervals, b.intervals):
        assert lo2 == pytest.approx(lo1, abs=1e-9) and hi2 == pytest.approx(hi1, abs=1e-9)
    # vfstab's figures of the two routes (python-control's cross-check is
    # compared with them in tests/test_margins.py, not here)
    ma = analysis.margins(task, "human", python_control=False)
    mb = analysis.margins(fixture, "human", python_control=False)
    for key in ("gain_margin", "phase_margin_deg", "delay_margin_s", "disk_margin"):
        assert getattr(mb, key) == pytest.approx(getattr(ma, key), rel=1e-7), key


@pytest.mark.slow
def test_root_locus_lmi_and_schedule_of_a_line_equal_the_path():
    ra, rb = analysis.kd_root_locus("path", "perfect", n=20), \
        analysis.kd_root_locus(Line(), "perfect", n=20)
    assert [k for k, _ in rb.crossings] == pytest.approx([k for k, _ in ra.crossings],
                                                          abs=1e-9)
    assert np.max(np.abs(np.sort_complex(ra.poles.ravel()) -
                         np.sort_complex(rb.poles.ravel()))) < 1e-9
    box = {"force": (1.0, 4.0)}
    ca = analysis.certify_box("path", "perfect", k_d=0.08, box=box)
    cb = analysis.certify_box(Line(), "perfect", k_d=0.08, box=box)
    assert ca.status == cb.status == "certified"
    sa = analysis.kd_schedule("path", "perfect", forces=[1.0, 2.0, 4.0])
    sb = analysis.kd_schedule(Point(), "perfect", forces=[1.0, 2.0, 4.0])
    assert np.allclose(sb.k_d, sa.k_d, rtol=1e-10) and \
        np.allclose(sb.spectral_radius, sa.spectral_radius, rtol=1e-10)


def test_gain_map_and_monte_carlo_of_a_plane_equal_the_path():
    x, y = ("force", 1.0, 4.0, 6), ("k_d", 0.0, 0.3, 5)
    ga = analysis.gain_map("path", "perfect", x=x, y=y)
    gb = analysis.gain_map(Plane(), "perfect", x=x, y=y)
    assert np.array_equal(ga.stable, gb.stable)
    assert np.allclose(gb.spectral_radius, ga.spectral_radius, rtol=1e-9)
    assert len(ga.boundary) == len(gb.boundary) == 6
    for (xa, pa), (xb, pb) in zip(ga.boundary, gb.boundary):
        assert xa == xb and len(pa) == len(pb) == 1
        for (lo1, hi1), (lo2, hi2) in zip(pa, pb):
            assert lo2 == pytest.approx(lo1, abs=1e-9) and hi2 == pytest.approx(hi1, abs=1e-9)
    assert gb.x_unit == "N" and analysis.gainmap.parameter_unit("force", Cone()) == "N m"
    ser = analysis.SerialExecutor()
    for k_d in (0.08, 0.19):  # all stable; near the boundary, a mixed population
        ma = analysis.monte_carlo_human("path", 40, seed=3, k_d=k_d, executor=ser,
                                        radius=True)
        mb = analysis.monte_carlo_human(Plane(), 40, seed=3, k_d=k_d, executor=ser,
                                        radius=True)
        assert np.allclose(mb.spectral_radius, ma.spectral_radius, rtol=1e-9)
        assert np.array_equal(mb.stable, ma.stable)
        assert np.array_equal(mb.certified, ma.certified)
    assert 0 < mb.stable_fraction < 1


@pytest.mark.slow
def test_recommend_kd_of_a_circle_meets_its_requirements():
    d = analysis.recommend_kd(Circle(), "perfect", force_range=(1.0, 4.0), n_forces=3)
    assert d.feasible
    for F_ in (1.0, 2.5, 4.0):  # checked at forces of the range, not only the grid
        m = analysis.margins(Circle(), "perfect", k_d=d.k_d, force=F_,
                             python_control=False)
        assert m.stable and m.gain_margin >= 2.0 - 1e-6
        assert m.phase_margin_deg >= 45.0 - 1e-3


def test_fixture_processes_pickle_to_one_instance_each():
    import pickle

    c = Circle(radius=0.03)
    analysis.stable_kd_intervals(c, "perfect")  # caches the derivation on c
    a, b = pickle.loads(pickle.dumps(c)), pickle.loads(pickle.dumps(c))
    assert a is b and a.radius == 0.03  # one instance per fixture in a process


# ------------------------------------------------------------ refusals
@pytest.mark.slow
def test_coupled_fixture_is_refused_by_name_by_the_scalar_plant():
    # the analyses take it through its m x m loop (tests/test_coupled.py)
    s = sp.Symbol("s", real=True)
    helix = Tube([0.02 * sp.cos(s), 0.02 * sp.sin(s), 0.01 * s], s, (0.3, 6.0))
    for call in (lambda: plant_arrays(helix, "perfect", **{
                     k: v for k, v in PATH.items() if k not in ("human_gain", "human_delay")}),):
        with pytest.raises(ValueError, match=r"task='fixture tube'.*couples the error "
                                             r"components \(m = 2.*its m x m loop is symbolic."
                                             r"fixture_mimo.fixture_mimo_arrays"):
            call()


def test_what_the_generic_route_does_not_have_is_refused():
    kw = {k: v for k, v in PATH.items() if k not in ("human_gain", "human_delay")}
    with pytest.raises(ValueError, match=r"velocity_bandwidth_hz=5.0 is not available for "
                                         r"task='fixture circle'"):
        plant_arrays(Circle(), "perfect", velocity_bandwidth_hz=5.0, **kw)
    # the force filter is available on a fixture: the line's equals the path's
    a = plant_arrays("path", "perfect", force_filter_hz=5.0, **kw).A
    b = plant_arrays(Line(), "perfect", force_filter_hz=5.0, **kw).A
    assert np.max(np.abs(a - b)) < 1e-12
    # simulate_sweep and the hand port take fixtures now
    # (tests/test_fixture_passivity_sweep.py)
    with pytest.raises(ValueError, match="time_variation='frame'"):
        analysis.certify_box(Circle(), "perfect", k_d=0.05, box={"force": (1.0, 4.0)})
    with pytest.raises(ValueError, match=r"task='banana'"):
        analysis.stable_kd_intervals("banana", "perfect")
