"""Stable gain sets and margins of m x m loops (analysis.mimo, issue 14).

References: closed forms (a rotation-coupled integrator pair, Jury's
conditions of the loop-at-a-time quadratic, the disk margin of g/(z - 1)
and of triangular and normal coupled loops), python-control's SISO
disk_margins, the scalar D-decomposition of a decoupled fixture, and the
Kronecker method against the characteristic-loci search.
"""

import math

import numpy as np
import pytest

from analysis.mimo import (disk_margin, fixture_mimo_stable_kd_intervals, loop_at_a_time,
                           mimo_gain_intervals, mimo_margins)


def _rot(phi):
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def _coupled_integrators(a, phi, dt=0.01):
    """``L = a/(z - 1) R(phi)``: closes (gain k) to ``z = 1 - k a e^{+-j phi}``."""
    return (np.eye(2), a * _rot(phi), np.eye(2), np.zeros((2, 2)), dt)


@pytest.mark.parametrize("method", ["kronecker", "loci"])
@pytest.mark.parametrize("phi", [0.0, 0.4, 1.1])
def test_rotation_coupled_integrators_closed_form(method, phi):
    a = 0.5
    st = mimo_gain_intervals(_coupled_integrators(a, phi), method=method)
    # |1 - k a e^{j phi}|^2 = 1  <=>  k = 2 cos(phi) / a
    assert len(st.intervals) == 1
    lo, hi = st.intervals[0]
    assert lo == pytest.approx(0.0, abs=1e-12)
    assert hi == pytest.approx(2 * math.cos(phi) / a, rel=1e-9)
    assert st.certified == (method == "kronecker")
    if method == "loci":
        assert "NOT certified" in st.note


def _delayed_coupled(a, phi, d):
    """Two integrators, each behind a d-tick delay line, coupled by R(phi)."""
    n1 = d + 1
    A1 = np.zeros((n1, n1))
    A1[0, 0] = 1.0
    A1[0, d] = 1.0 if d else 0.0
    for i in range(1, d):
        A1[i + 1, i] = 1.0
    b1 = np.zeros(n1)
    if d:
        b1[1] = 1.0
    else:
        A1[0, 0], b1[0] = 1.0, 1.0
    A = np.kron(np.eye(2), A1)
    B = np.kron(a * _rot(phi), b1[:, None])
    C = np.kron(np.eye(2), np.eye(1, n1))
    return A, B, C, np.zeros((2, 2)), 1.0


@pytest.mark.slow
def test_loci_search_equals_kronecker_on_a_delayed_coupled_loop():
    # 22 states: the certified Kronecker method (auto) against the loci search
    L = _delayed_coupled(0.05, 0.7, 10)
    a = mimo_gain_intervals(L, method="loci")
    b = mimo_gain_intervals(L)
    assert a.method == "characteristic-loci" and b.method == "kronecker"
    assert len(a.intervals) == len(b.intervals) >= 1
    for (a0, a1), (b0, b1) in zip(a.intervals, b.intervals):
        assert a0 == pytest.approx(b0, abs=1e-9) and a1 == pytest.approx(b1, rel=1e-9)


def test_decoupled_fixture_equals_the_scalar_d_decomposition():
    from analysis.fixture_stability import fixture_stable_kd_intervals
    from models.fixtures import Point
    from models.params import paper_design

    kw = paper_design("path", "perfect")
    kw.pop("k_d")
    a = fixture_mimo_stable_kd_intervals(Point(), "perfect", **kw)
    b = fixture_stable_kd_intervals(Point(), "perfect", **kw)
    assert a.certified and len(a.intervals) == len(b.intervals) == 1
    assert a.intervals[0][0] == pytest.approx(0.0, abs=1e-9)
    assert a.intervals[0][1] == pytest.approx(b.intervals[0][1], rel=1e-9)  # 0.191743


@pytest.mark.slow
def test_decoupled_fixture_human_by_the_structured_method():
    from analysis.fixture_stability import fixture_stable_kd_intervals
    from models.fixtures import Point
    from models.params import paper_design

    kw = paper_design("path", "human")
    kw.pop("k_d")
    a = fixture_mimo_stable_kd_intervals(Point(), "human", **kw)  # 141 states, m = 3
    b = fixture_stable_kd_intervals(Point(), "human", **kw)
    # above 24 states: the rank-m structured problem (analysis/rankm.py), certified
    # (its loci check agrees), against the scalar D-decomposition of one copy
    assert a.method == "structured" and a.certified
    assert a.intervals[0][1] == pytest.approx(b.intervals[0][1], rel=1e-9)  # 0.193404


# ------------------------------------------------------------------ margins
@pytest.mark.parametrize("g", [0.2, 0.5, 1.0, 1.6])
def test_disk_margin_of_an_integrator_closed_form(g):
    # S - T = (z - 1 - g)/(z - 1 + g), largest at z = -1: (2 + g)/(2 - g)
    dm = disk_margin((np.eye(1), g * np.eye(1), np.eye(1), np.zeros((1, 1)), 0.01))
    alpha = 2 * (2 - g) / (2 + g)
    assert dm.alpha == pytest.approx(alpha, rel=1e-9)
    assert dm.gain_margin[1] == pytest.approx(2 / g, rel=1e-9)  # the exact gain margin
    assert dm.phase_margin_deg == pytest.approx(math.degrees(2 * math.atan(alpha / 2)), rel=1e-9)
    assert dm.frequency == pytest.approx(math.pi / 0.01, rel=1e-6)


def test_disk_margin_against_python_control_siso():
    import control

    L = control.tf([0.3, 0.05], [1.0, -1.2, 0.3], 0.01)
    dm = disk_margin(L)
    w = np.linspace(1e-4, math.pi / 0.01, 20001)
    ref = control.disk_margins(L, w)[0]
    assert dm.alpha == pytest.approx(float(ref), rel=1e-6)


def test_multiloop_disk_margin_triangular_coupling():
    # L = [[l1, c l1], [0, l2]], l_i = g_i/(z - 1): S - I/2 is triangular, so
    # mu = max_i |1/(1 + l_i) - 1/2| (det(I - M Delta) = prod(1 - M_ii d_i))
    # whatever c; sigma_max grows with c.  alpha = min_i 2 (2 - g_i)/(2 + g_i)
    g1, g2, c = 0.5, 1.2, 5.0
    A, C = np.eye(2), np.eye(2)
    B = np.array([[g1, c * g1], [0.0, g2]])
    dm = disk_margin((A, B, C, np.zeros((2, 2)), 1.0))
    want = min(2 * (2 - g) / (2 + g) for g in (g1, g2))
    assert dm.exact
    assert dm.alpha == pytest.approx(want, rel=1e-6)


def test_multiloop_disk_margin_normal_coupling():
    # L = g/(z - 1) R(phi) is normal: mu = sigma_max = spectral radius of
    # S - I/2, whose eigenvalues are (z - 1 - g e^{+-j phi}) / (2 (z - 1 + g e^{+-j phi}))
    g, phi = 0.4, 0.6
    dm = disk_margin(_coupled_integrators(g, phi, dt=1.0))
    z = np.exp(1j * np.linspace(0, math.pi, 200001))
    peak = max(np.max(np.abs((z - 1 - g * np.exp(s * 1j * phi))
                             / (z - 1 + g * np.exp(s * 1j * phi)))) / 2 for s in (1, -1))
    assert dm.alpha == pytest.approx(1 / peak, rel=1e-8)


def test_loop_at_a_time_against_jury():
    # channel 0 broken, channel 1 closed, of L = a/(z - 1) R(phi):
    # k L_0 closes to z^2 + (ac - 2 + k ac) z + (1 - ac - k ac + k a^2)
    # (c = cos phi); Jury: |q| < 1, |p| < 1 + q
    a, phi = 0.5, 0.7
    c = math.cos(phi)
    mm = mimo_margins(_coupled_integrators(a, phi))
    assert mm.stable

    def jury(k):
        p, q = a * c - 2 + k * a * c, 1 - a * c - k * a * c + k * a * a
        return abs(q) < 1 and abs(p) < 1 + q
    ks = np.linspace(1e-6, 20, 400001)
    ok = np.array([jury(k) for k in ks])
    assert ok[np.argmin(np.abs(ks - 1))]
    first_bad = ks[np.argmax(~ok & (ks > 1))]
    for lm in mm.loop_at_a_time:
        assert lm.gain_margin == pytest.approx(first_bad, abs=1e-4)
    assert mm.gain_margin == pytest.approx(first_bad, abs=1e-4)
    assert len(loop_at_a_time(_coupled_integrators(a, phi))) == 2


def test_unstable_loop_has_no_margins():
    mm = mimo_margins(_coupled_integrators(0.5, 0.0, dt=1.0)[:2] + (5 * np.eye(2),
                                                                    np.zeros((2, 2)), 1.0))
    assert not mm.stable and mm.gain_margin is None and mm.disk.alpha is None
    assert mm.describe().startswith("UNSTABLE")


def test_bad_loops_are_refused():
    with pytest.raises(ValueError, match="feedthrough"):
        mimo_gain_intervals((np.eye(2), np.eye(2), np.eye(2), np.eye(2)))
    with pytest.raises(ValueError, match="square loop"):
        mimo_gain_intervals((np.eye(2), np.ones((2, 1)), np.eye(2), np.zeros((2, 1))))
    with pytest.raises(ValueError, match="method="):
        mimo_gain_intervals(_coupled_integrators(0.5, 0.1), method="magic")
    with pytest.raises(ValueError, match="n_freq"):
        disk_margin(_coupled_integrators(0.5, 0.1), n_freq=3)
    with pytest.raises(TypeError):
        mimo_gain_intervals([1, 2, 3])


@pytest.mark.slow
def test_helix_tube_stable_set_and_margins():
    import sympy as sp

    from analysis.fixture_stability import fixture_stable_kd_intervals
    from analysis.mimo import fixture_mimo_margins
    from models.fixtures import Tube
    from models.params import paper_design

    s = sp.Symbol("s")
    tube = Tube([5e-5 * sp.cos(s), 5e-5 * sp.sin(s), 0.002 * s], s, (0.0, 20.0),
                axis=(0.0, 0.0, 1.0))
    kw = paper_design("path", "perfect")
    kw.pop("k_d")
    st = fixture_stable_kd_intervals(tube, "perfect", **kw)  # dispatches to the m x m loop
    assert st.method == "kronecker" and st.certified
    (lo, hi), = st.intervals
    # measured 0.191079 (the line's 0.191743; the simulator's growth rate
    # crosses zero within 1 % of it: tests/test_fixture_mimo.py)
    assert lo == pytest.approx(0.0, abs=1e-9) and 0.185 < hi < 0.195
    mm = fixture_mimo_margins(tube, "perfect", k_d=0.05, **kw)
    assert mm.stable and mm.disk.exact
    # the multiloop disk margin cannot exceed any loop-at-a-time one
    assert mm.disk.alpha <= min(d.alpha for d in mm.loop_at_a_time_disk) * (1 + 1e-9)
    assert mm.gain_margin > 1 and mm.to_dict()["disk"]["alpha"] == mm.disk.alpha


def test_matrix_loops_do_not_import_python_control():
    """A loop given as matrices needs no python-control (~1 s to import):
    ``disk_margin`` and ``mimo_gain_intervals`` of a tuple leave it
    unimported, and a family that imports it inside its own call is still
    read as a python-control system.  Reference: the integrator-free 2 x 2
    loop ``A = [[.5, .1], [0, .3]]``, ``B = I``, ``C = .2 I`` (same numbers
    with and without python-control)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from analysis.mimo import disk_margin, mimo_gain_intervals\n"
        "from analysis.loop_family import family_gain_intervals\n"
        "A = np.array([[0.5, 0.1], [0.0, 0.3]]); B = np.eye(2); C = 0.2 * np.eye(2)\n"
        "L = (A, B, C, np.zeros((2, 2)), 0.001)\n"
        "a = disk_margin(L).alpha; s = mimo_gain_intervals(L).intervals\n"
        "f = family_gain_intervals((A, -B @ C), dt=0.001).intervals\n"
        "print('control' in sys.modules)\n"
        "def fam(k):\n"
        "    import control\n"
        "    return control.ss(A - k * B @ C, B, C, 0.0, 0.001)\n"
        "g = family_gain_intervals(fam).intervals\n"
        "print(repr((a, s, f, g)))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split("\n")
    assert out[0] == "False"
    a, s, f, g = eval(out[1])
    import control

    L = control.ss([[0.5, 0.1], [0.0, 0.3]], np.eye(2), 0.2 * np.eye(2), np.zeros((2, 2)),
                   0.001)
    assert a == disk_margin(L).alpha
    assert s == mimo_gain_intervals(L).intervals
    assert f == g


def test_structured_tangency_missed_by_the_candidates_is_not_certified():
    """audit12: a root pair touching the unit circle at one gain inside a
    piece.  ``A(k) = T^-1 [[0, k/2], [-(2 - k/2), 0]] T`` (``T`` integer,
    unimodular: every entry of ``A0``, ``A1`` is an exact double) has the
    roots ``+-j sqrt((k/2)(2 - k/2))``: ``|z| = 1`` exactly at ``k = 2``
    (closed form; trace 0 and determinant 1 of ``A(2)`` in exact rational
    arithmetic below), so the exact stable set is ``(0, 2) u (2, 2 + 2 sqrt 2)``.
    With this ``T`` (condition number ~ 400) the structured problem's
    candidates near 2 come out 3e-7 below it and the piece above them
    contains ``k = 2``: main reported it certified.  The pieces' checks of
    the Kronecker method (analysis.loop_sets._unresolved: the radius one
    tolerance inside each end, the test points' power/Stein certificate)
    make it NOT certified, with the reason in the note, to_dict and describe."""
    from fractions import Fraction

    T = np.array([[-5.0, 3.0], [-17.0, 10.0]])
    Ti = np.array([[10.0, -3.0], [17.0, -5.0]])
    A0 = Ti @ np.array([[0.0, 0.0], [-2.0, 0.0]]) @ T
    A1 = Ti @ np.array([[0.0, 1.0], [1.0, 0.0]]) @ T / 2.0
    M = [[Fraction(a) + 2 * Fraction(b) for a, b in zip(r0, r1)] for r0, r1 in zip(A0, A1)]
    assert M[0][0] + M[1][1] == 0 and M[0][0] * M[1][1] - M[0][1] * M[1][0] == 1
    st = mimo_gain_intervals((A0, -A1, np.eye(2), np.zeros((2, 2))), bounds=(0.0, 6.0),
                             method="structured")
    hi = 2.0 + 2.0 * math.sqrt(2.0)
    assert abs(st.intervals[-1][1] - hi) <= 1e-9 * hi
    inside = any(a < 2.0 - 1e-9 * 2 and 2.0 + 1e-9 * 2 < b for a, b in st.intervals)
    assert not (inside and st.certified)
    if inside:  # the case constructed (the reduced problem's candidates as of audit12)
        assert not st.certified and st.note.startswith("NOT certified: at k = ")
        assert st.to_dict()["certified"] is False
        assert "NOT certified" in st.describe()


@pytest.mark.parametrize("method", ["kronecker", "structured"])
def test_short_piece_points_need_the_certificate(method, monkeypatch):
    """audit12 (wiring): a piece shorter than the four tolerances
    analysis.loop_sets._unresolved looks at had no proof at all: its test
    point and closed range ends were decided by ``rho + 1e-10 < 1``.
    ``L = 0.5/(z - 1) R(60 deg)`` (closed form: stable for ``0 < k < 2``,
    roots ``1 - 0.5 k e^{+-j pi/3}``) on ``(1, 1 + 1e-12)``: with the
    power/Stein certificate it is the closed piece, certified; with the
    certificate forced to prove nothing (main: still certified) it is NOT
    certified, the test point named, and the range ends left open."""
    c, s = math.cos(math.pi / 3), math.sin(math.pi / 3)
    L = (np.eye(2), 0.5 * np.array([[c, -s], [s, c]]), np.eye(2), np.zeros((2, 2)))
    bounds = (1.0, 1.0 + 1e-12)
    st = mimo_gain_intervals(L, bounds=bounds, method=method)
    assert st.intervals == (bounds,) and st.closed == ((True, True),) and st.certified

    import analysis.matrix_verdict as mv

    monkeypatch.setattr(mv, "matrix_verdicts", lambda A, eta=mv.MATRIX_ETA: (
        np.zeros(np.shape(A)[:-2], bool), np.zeros(np.shape(A)[:-2], bool)))
    st = mimo_gain_intervals(L, bounds=bounds, method=method)
    assert st.intervals == (bounds,) and st.closed == ((False, False),)
    assert not st.certified and st.to_dict()["certified"] is False
    assert st.note.startswith("NOT certified: the test point k = ")
    assert "range ends left open" in st.note and "NOT certified" in st.describe()


def test_short_piece_of_a_siso_loop_needs_the_certificate(monkeypatch):
    """audit12 (wiring), loop_gain_intervals: ``0.5/(z - 0.5)`` closes to
    ``z = 0.5 - 0.5 k`` (stable for ``-1 < k < 3``); the piece ``(1, 1 + 1e-12)``
    is closed and certified with the power/Stein certificate, NOT certified
    with its ends open when the certificate proves nothing (main: certified)."""
    import control

    import analysis.matrix_verdict as mv
    from analysis.loops import loop_gain_intervals

    L = control.tf([0.5], [1.0, -0.5], 0.1)
    bounds = (1.0, 1.0 + 1e-12)
    st = loop_gain_intervals(L, bounds=bounds)
    assert st.intervals == (bounds,) and st.closed == ((True, True),) and st.certified
    monkeypatch.setattr(mv, "matrix_verdicts", lambda A, eta=mv.MATRIX_ETA: (
        np.zeros(np.shape(A)[:-2], bool), np.zeros(np.shape(A)[:-2], bool)))
    st = loop_gain_intervals(L, bounds=bounds)
    assert st.closed == ((False, False),) and not st.certified
    assert st.note.startswith("NOT certified: the test point k = ")
