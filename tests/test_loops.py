"""A user's own python-control loop: exact gain sets, margins, root locus.

References: the Jury conditions of first- and second-order characteristic
polynomials (closed forms, whose boundaries are the roots of linear functions
of the gain), the task analysis of :mod:`analysis.stability` (an independent
route through the plant arrays), and eigenvalues.
"""

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from analysis.loops import loop_gain_intervals, loop_margins, loop_root_locus
from analysis.stability import stable_kd_intervals
from models.params import paper_design
from symbolic import fixture_loop


# --------------------------------------------------------------------------
# closed-form references
# --------------------------------------------------------------------------
def _jury2(p2, p1, p0):
    """Schur stability of p2 z^2 + p1 z + p0 (Jury, p2 != 0)."""
    if p2 < 0:
        p2, p1, p0 = -p2, -p1, -p0
    return abs(p0) < p2 and p2 + p1 + p0 > 0 and p2 - p1 + p0 > 0


def _jury2_intervals(num, den, lo, hi):
    """Exact stable k-set of den + k num (degree 2) from the Jury conditions.

    Every condition changes sign only at a root of a linear function of k
    (p2, p0 - p2, p0 + p2, p2 + p1 + p0, p2 - p1 + p0), so the candidate
    boundaries are those roots; each sub-interval is decided at its midpoint.
    """
    num = np.concatenate([np.zeros(3 - len(num)), num])
    den = np.asarray(den, dtype=float)

    def p(k):
        return den + k * num

    lin = []
    for a, b in [(den[0], num[0]), (den[2] - den[0], num[2] - num[0]),
                 (den[2] + den[0], num[2] + num[0]),
                 (den.sum(), num.sum()),
                 (den[0] - den[1] + den[2], num[0] - num[1] + num[2])]:
        if b != 0:
            lin.append(-a / b)
    cand = sorted(x for x in set(lin) if lo < x < hi)
    edges = [lo] + cand + [hi]
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = 0.5 * (a + b) if math.isfinite(b) else 2 * a + 1.0
        c = p(m)
        if c[0] != 0 and _jury2(*c):
            if out and out[-1][1] == a and _jury2(*p(a)) and p(a)[0] != 0:
                out[-1] = (out[-1][0], b)
            else:
                out.append((a, b))
    return out


def test_second_order_closed_form():
    """0.5/(z^2 - z): z^2 - z + 0.5 k, stable for 0 < k < 2 (Jury)."""
    s = loop_gain_intervals(control.tf([0.5], [1.0, -1.0, 0.0], 1.0))
    assert s.parameter == "k" and s.method == "d-decomposition"
    assert len(s.intervals) == 1
    lo, hi = s.intervals[0]
    assert lo == 0.0 and hi == pytest.approx(2.0, abs=1e-12)
    # the boundary root pair is on the unit circle at 60 deg (z^2 - z + 1)
    c = [c for c in s.crossings if c.boundary and c.value > 1][0]
    assert abs(c.z - np.exp(1j * np.pi / 3)) < 1e-9


def test_first_order_both_signs():
    """0.5/(z - 0.5): z = 0.5 - 0.5 k, stable for -1 < k < 3."""
    s = loop_gain_intervals(control.tf([0.5], [1.0, -0.5], 0.1), bounds=(-10.0, 10.0))
    assert len(s.intervals) == 1
    lo, hi = s.intervals[0]
    assert lo == pytest.approx(-1.0, abs=1e-12) and hi == pytest.approx(3.0, abs=1e-12)
    assert s.dt == 0.1


def _coef(lo, hi):
    """Coefficients on a 1e-6 lattice: no subnormal or near-zero values whose
    ratios overflow the Jury reference's linear roots."""
    return st.integers(int(lo * 1e6), int(hi * 1e6)).map(lambda i: i / 1e6)


@settings(max_examples=60, deadline=None)
@given(a1=_coef(-2.5, 2.5), a0=_coef(-1.5, 1.5),
       b2=st.sampled_from([0.0, 0.0, 0.3, -0.4, 1.0]),
       b1=_coef(-2.0, 2.0), b0=_coef(-2.0, 2.0))
def test_second_order_against_jury(a1, a0, b2, b1, b0):
    """Random second-order loops, strictly proper or not, against Jury."""
    num = [b2, b1, b0] if b2 else [b1, b0]
    if np.allclose(num, 0):
        return
    den = [1.0, a1, a0]
    lo, hi = -20.0, 20.0
    ref = _jury2_intervals(np.array(num, float), den, lo, hi)
    got = loop_gain_intervals(control.tf(num, den, 0.01), bounds=(lo, hi)).intervals
    # drop reference slivers narrower than the tolerance (touching roots)
    ref = [p for p in ref if p[1] - p[0] > 1e-7]
    got = [p for p in got if p[1] - p[0] > 1e-7]
    assert len(got) == len(ref), (num, den, got, ref)
    for (a, b), (c, d) in zip(got, ref):
        assert a == pytest.approx(c, abs=1e-8 * max(1, abs(c)))
        assert b == pytest.approx(d, abs=1e-8 * max(1, abs(d)))


def test_unbounded_end_is_decided():
    """(z + 0.5)/(z^2) closes to z^2 + k z + 0.5 k: the roots tend to the
    zero -0.5 and to infinity, so large k is unstable; Jury: 0 < k < 2."""
    s = loop_gain_intervals(control.tf([1.0, 0.5], [1.0, 0.0, 0.0], 1.0))
    ref = _jury2_intervals(np.array([1.0, 0.5]), [1.0, 0.0, 0.0], 0.0, math.inf)
    assert len(s.intervals) == len(ref) == 1
    assert s.intervals[0][1] == pytest.approx(ref[0][1], abs=1e-12)


def test_biproper_stable_to_infinity():
    """L = (z - 0.2)/(z - 2): (1 + k) z - 2 - 0.2 k, root (2 + 0.2 k)/(1 + k):
    stable for k > 1.5 up to infinity (the root tends to the zero 0.2)."""
    s = loop_gain_intervals(control.tf([1.0, -0.2], [1.0, -2.0], 1.0))
    assert len(s.intervals) == 1
    lo, hi = s.intervals[0]
    # |2 + 0.2k| < |1 + k|, k > 0: 2 + 0.2 k < 1 + k  <=>  k > 1.25
    assert lo == pytest.approx(1.25, abs=1e-12) and hi == math.inf


def test_ill_posed_gain_is_a_boundary():
    """L = -0.5 z/(z - 0.1) has D = -0.5: 1 + kD = 0 at k = 2 (not well posed).
    Root: (1 - 0.5 k) z = 0.1, z = 0.1 / (1 - 0.5 k): stable for |1 - 0.5k| > 0.1,
    i.e. k < 1.8 or k > 2.2; k = 2 itself is excluded."""
    s = loop_gain_intervals(control.tf([-0.5, 0.0], [1.0, -0.1], 1.0), bounds=(0.0, 10.0))
    assert len(s.intervals) == 2
    (a, b), (c, d) = s.intervals
    assert a == 0.0 and b == pytest.approx(1.8, abs=1e-12)
    assert c == pytest.approx(2.2, abs=1e-12) and d == 10.0


def test_hidden_unstable_mode_makes_every_gain_unstable():
    """A StateSpace with an uncontrollable mode at z = 1.5: internally unstable."""
    A = np.diag([0.5, 1.5])
    B = np.array([[1.0], [0.0]])
    C = np.array([[1.0, 1.0]])
    s = loop_gain_intervals(control.ss(A, B, C, 0.0, 1.0))
    assert s.intervals == ()
    # its transfer function has no such mode: stable for |0.5 - k| < 1
    t = loop_gain_intervals(control.tf([1.0], [1.0, -0.5], 1.0))
    assert t.intervals[0][1] == pytest.approx(1.5, abs=1e-12)


def test_pieces_are_stable_and_gaps_unstable_by_eigenvalues():
    """Random fourth-order loops: every piece stable at random interior points,
    every gap unstable (eigenvalues of the closed-loop matrix)."""
    rng = np.random.default_rng(4)
    for _ in range(20):
        den = np.poly(rng.uniform(-0.9, 0.9, 4) * np.exp(1j * rng.uniform(0, 0, 4))).real
        num = rng.normal(size=3)
        L = control.tf(num, den, 1.0)
        s = loop_gain_intervals(L, bounds=(-50.0, 50.0))
        ss = control.tf2ss(L)
        A, B, C = ss.A, ss.B, ss.C

        def rho(k):
            return np.max(np.abs(np.linalg.eigvals(A - k * B @ C)))

        edges = [-50.0] + [e for p in s.intervals for e in p] + [50.0]
        for lo, hi in s.intervals:
            for t in rng.uniform(0.01, 0.99, 3):
                assert rho(lo + t * (hi - lo)) < 1.0
        pts = sorted(set(edges))
        for a, b in zip(pts[:-1], pts[1:]):
            m = 0.5 * (a + b)
            if not any(lo < m < hi for lo, hi in s.intervals) and b - a > 1e-6:
                assert rho(m) >= 1.0 - 1e-12


@pytest.mark.parametrize("task,user", [("path", "perfect"), ("rcm", "perfect"),
                                       ("path", "human")])
def test_fixture_loop_agrees_with_task_analysis(task, user):
    """The fixture loop handed in as a user's loop: its gain set in k is the
    task analysis' stable g-set scaled by the design's g (independent routes:
    the D-decomposition of the plant arrays in g against the pencil of the
    python-control state space in k)."""
    d = paper_design(task, user)
    d = dict(d, k_d=0.05)
    g0 = d["k_d"] / (1 - d["k_d"])
    L = fixture_loop(task, user, **d)
    s = loop_gain_intervals(L)
    rest = {k: v for k, v in d.items() if k != "k_d"}
    ref = stable_kd_intervals(task, user, **rest)
    g_ref = [(lo / (1 - lo) if lo < 1 else math.inf, hi / (1 - hi) if hi < 1 else math.inf)
             for lo, hi in ref.intervals]
    assert len(s.intervals) == len(g_ref)
    for (a, b), (c, e) in zip(s.intervals, g_ref):
        assert a * g0 == pytest.approx(c, rel=1e-8, abs=1e-12)
        if math.isfinite(e):
            assert b * g0 == pytest.approx(e, rel=1e-8)
        else:
            assert b == math.inf


# --------------------------------------------------------------------------
# margins
# --------------------------------------------------------------------------
def test_margins_integrator_closed_form():
    """a/(z - 1): GM 2/a through z = -1, PM 90 - asin(a/2) deg at
    w_c = 2 asin(a/2)/T, delay margin PM/w_c."""
    a, T = 0.5, 0.01
    m = loop_margins(control.tf([a], [1.0, -1.0], T))
    assert m.stable
    assert m.gain_margin == pytest.approx(2 / a, rel=1e-12)
    assert m.phase_crossover_frequency == pytest.approx(math.pi / T, rel=1e-12)
    pm = 90 - math.degrees(math.asin(a / 2))
    wc = 2 * math.asin(a / 2) / T
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-9)
    assert m.crossover_frequency == pytest.approx(wc, rel=1e-9)
    assert m.delay_margin_s == pytest.approx(math.radians(pm) / wc, rel=1e-9)
    assert m.checks["phase_margin_eig_distance"] < 1e-8
    assert abs(m.checks["gain_margin_rho_minus_1"]) < 1e-9
    # python-control 0.10.2 misses the z = -1 crossover: flagged, not trusted
    assert not m.control["gm_agrees"]
    assert m.control["pm_agrees"]


def test_margins_of_the_issue_example():
    """0.5/(z^2 - z): gain margin 2 (roots e^{+-j pi/3} at k = 2)."""
    m = loop_margins(control.tf([0.5], [1.0, -1.0, 0.0], 1.0))
    assert m.gain_margin == pytest.approx(2.0, rel=1e-12)
    assert m.phase_crossover_frequency == pytest.approx(math.pi / 3, rel=1e-9)
    # |L| = 1 at |e^{jw} - 1| = 0.5: w = 2 asin(1/4)
    assert m.crossover_frequency == pytest.approx(2 * math.asin(0.25), rel=1e-9)
    assert m.checks["phase_margin_eig_distance"] < 1e-8


def test_margins_with_feedthrough():
    """L = 0.4 (z + 0.5)/(z (z - 0.5)) + 0.1 (biproper): the phase margin's
    eigenvalue check holds and |L(e^{jw_c})| = 1."""
    L = control.tf([0.4, 0.2], [1.0, -0.5, 0.0], 1.0) + control.tf([0.1], [1.0], 1.0)
    m = loop_margins(L)
    assert m.stable
    if math.isfinite(m.phase_margin_deg):
        wc = m.crossover_frequency
        val = complex(np.squeeze(L(np.exp(1j * wc))))
        assert abs(abs(val) - 1.0) < 1e-9
        assert m.checks["phase_margin_eig_distance"] < 1e-8


def test_unstable_loop_has_no_margins():
    m = loop_margins(control.tf([3.0], [1.0, -1.0], 1.0))   # z = 1 - 3
    assert not m.stable and m.gain_margin is None and m.phase_margin_deg is None
    assert m.to_dict()["gain_margin"] is None


# --------------------------------------------------------------------------
# root locus
# --------------------------------------------------------------------------
def test_root_locus_matches_closed_form():
    """z^2 - z + 0.5 k: poles (1 +- sqrt(1 - 2k))/2."""
    L = control.tf([0.5], [1.0, -1.0, 0.0], 1.0)
    k = np.linspace(0.0, 3.0, 31)
    rl = loop_root_locus(L, k)
    ref = np.array([np.roots([1.0, -1.0, 0.5 * x]) for x in k])
    for row, r in zip(rl.poles, ref):
        assert np.allclose(np.sort_complex(row), np.sort_complex(r), atol=1e-7)
    assert np.array_equal(rl.stable, (k > 0) & (k < 2))   # k = 0: pole at z = 1
    assert any(abs(c.value - 2.0) < 1e-12 for c in rl.crossings)


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------
def test_bad_inputs_name_the_argument():
    with pytest.raises(TypeError, match="L must be a python-control"):
        loop_gain_intervals([1, 2])
    with pytest.raises(ValueError, match="discrete-time"):
        loop_gain_intervals(control.tf([1.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match="SISO"):
        loop_gain_intervals(control.ss(np.eye(2), np.eye(2), np.eye(2), 0, 1.0))
    with pytest.raises(ValueError, match="bounds"):
        loop_gain_intervals(control.tf([1.0], [1.0, 0.0], 1.0), bounds=(1.0, 0.0))
    with pytest.raises(ValueError, match="bounds"):
        loop_gain_intervals(control.tf([1.0], [1.0, 0.0], 1.0), bounds="x")
    with pytest.raises(ValueError, match="n must be an integer"):
        loop_root_locus(control.tf([1.0], [1.0, 0.0], 1.0), n=2.5)


def test_roots_on_the_circle_for_a_range_of_gains_are_not_stable():
    """z/(z^2 + z + 1): z^2 + (1 + k) z + 1 has |z| = 1 for -3 < k < 1
    (product of the roots 1): never asymptotically stable (Jury: |p0| < p2 fails)."""
    s = loop_gain_intervals(control.tf([1.0, 0.0], [1.0, 1.0, 1.0], 1.0), bounds=(-20, 20))
    assert s.intervals == ()


def test_open_loop_poles_on_the_circle():
    """1/(z^2 + 1): z^2 + 1 + k, stable for -2 < k < 0; the crossing at k = 0
    (poles at +-j) is where Q is infinite."""
    s = loop_gain_intervals(control.tf([1.0], [1.0, 0.0, 1.0], 1.0), bounds=(-20, 20))
    assert len(s.intervals) == 1
    assert s.intervals[0][0] == pytest.approx(-2.0, abs=1e-12)
    assert s.intervals[0][1] == 0.0


# --------------------------------------------------------------------------
# affine families of any rank
# --------------------------------------------------------------------------
from analysis.loops import family_gain_intervals  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(a1=_coef(-2.5, 2.5), a0=_coef(-1.5, 1.5),
       b1=_coef(-2.0, 2.0), b0=_coef(-2.0, 2.0))
def test_companion_family_against_jury(a1, a0, b1, b0):
    """A(k) = companion of z^2 + (a1 + k b1) z + (a0 + k b0): rank-two slope
    when both b's are non-zero; reference: the Jury conditions."""
    if b1 == 0 and b0 == 0:
        return
    A0 = np.array([[0.0, 1.0], [-a0, -a1]])
    A1 = np.array([[0.0, 0.0], [-b0, -b1]])
    lo, hi = -20.0, 20.0
    ref = [p for p in _jury2_intervals(np.array([b1, b0]), [1.0, a1, a0], lo, hi)
           if p[1] - p[0] > 1e-7]
    got = [p for p in family_gain_intervals((A0, A1), bounds=(lo, hi)).intervals
           if p[1] - p[0] > 1e-7]
    assert len(got) == len(ref), (got, ref)
    for (a, b), (c, d) in zip(got, ref):
        assert a == pytest.approx(c, abs=1e-8 * max(1, abs(c)))
        assert b == pytest.approx(d, abs=1e-8 * max(1, abs(d)))


def test_full_rank_family_against_eigenvalues():
    """A(k) = A0 + k A1 with dense random A1 (full rank): every piece stable
    at random interior points, every gap unstable (eigenvalues)."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        A0 = rng.normal(size=(4, 4)) * 0.3
        A1 = rng.normal(size=(4, 4)) * 0.3
        s = family_gain_intervals((A0, A1), bounds=(-5.0, 5.0))
        rho = lambda k: np.max(np.abs(np.linalg.eigvals(A0 + k * A1)))  # noqa: E731
        for lo, hi in s.intervals:
            for t in rng.uniform(0.01, 0.99, 4):
                assert rho(lo + t * (hi - lo)) < 1.0
            for b in (lo, hi):
                if -5.0 < b < 5.0:
                    assert abs(rho(b) - 1.0) < 1e-8
        pts = sorted({-5.0, 5.0} | {e for p in s.intervals for e in p})
        for a, b in zip(pts[:-1], pts[1:]):
            m = 0.5 * (a + b)
            if not any(lo < m < hi for lo, hi in s.intervals):
                assert rho(m) >= 1.0 - 1e-12


def test_family_from_python_control_and_not_affine():
    """family(k) -> StateSpace; a family quadratic in k is refused."""
    def fam(k):
        return control.ss([[0.5, k], [0.0, 0.2]], [[1.0], [0.0]], [[1.0, 0.0]], 0.0, 0.1)
    s = family_gain_intervals(fam, bounds=(-10, 10))
    assert s.intervals == ((-10.0, 10.0),) and s.dt == 0.1   # triangular: poles 0.5, 0.2
    # a callable's affinity is sampled: the note says which family the set is of
    assert "checked at k = -0.7 and 2.3 only" in s.note
    assert "checked at" not in family_gain_intervals(
        (np.array([[0.5]]), np.array([[0.1]])), bounds=(-1, 1)).note

    def quad(k):
        return np.array([[0.5 * k * k]])
    with pytest.raises(ValueError, match="not affine"):
        family_gain_intervals(quad)
    with pytest.raises(TypeError, match="family must be"):
        family_gain_intervals(3.0)


# --------------------------------------------------------------------------
# LMI certificate of a user's family
# --------------------------------------------------------------------------
from analysis.loops import certify_family  # noqa: E402


def test_certify_family_known_switching_counterexample():
    """Two Schur-stable matrices whose switching is unstable: A1 = [[0, 1.8],
    [0, 0]] and its transpose are nilpotent (spectral radius 0), but A1 A2 =
    diag(3.24, 0): alternating them grows, so no certificate may exist for
    theta switching between them (the reference is this product)."""
    A1 = np.array([[0.0, 2.0], [0.0, 0.0]]) * 0.9
    A2 = np.array([[0.0, 0.0], [2.0, 0.0]]) * 0.9
    r = certify_family(lambda t: (1 - t) * A1 + t * A2, {"t": (0.0, 1.0)})
    assert np.max(np.abs(np.linalg.eigvals(A1 @ A2))) > 1   # the counterexample
    assert not r.certified and r.proof is None


def test_certify_family_certified_bound_is_sound():
    """x+ = [[0.5, theta], [0, 0.5]] x: certified for |theta| <= 0.3 (a
    common P exists for every bounded off-diagonal: diag(1, p), p large);
    the certificate's contraction bounds the growth of random switching."""
    r = certify_family(lambda theta: [[0.5, theta], [0.0, 0.5]], {"theta": (-0.3, 0.3)},
                       degrees={"theta": 1})
    assert r.certified and r.proof == "lmi" and "every sample" in r.claim
    assert "not a proof" not in r.claim and r.to_dict()["degrees_declared"]
    rng = np.random.default_rng(0)
    x = np.array([1.0, 1.0])
    for _ in range(200):
        x = np.array([[0.5, rng.uniform(-0.3, 0.3)], [0.0, 0.5]]) @ x
    assert np.linalg.norm(x) < 1e-20


def test_certify_family_sampled_degrees_are_not_a_proof():
    """audit10: a callable's degrees found from samples prove nothing between
    the samples.  A(t) = [[0.5 + 0.7 exp(-((t - 0.37) / 1e-6)^2), 0], [0.1,
    0.4]] is constant at every sample point (degree 0 found), yet A(0.37) =
    [[1.2, 0], [0.1, 0.4]] (exactly: exp(0) = 1) has the eigenvalue 1.2 (a
    triangular matrix).  Before, certified with proof "lmi"; now the result
    says "numerical enclosure" in its object, claim and JSON.  Declared
    degrees give "lmi"; a declaration the samples contradict raises."""
    def bump(t):
        return [[0.5 + 0.7 * np.exp(-((t - 0.37) / 1e-6) ** 2), 0.0], [0.1, 0.4]]

    assert np.array(bump(0.37))[0, 0] == 1.2
    r = certify_family(bump, {"t": (0.0, 1.0)})
    assert r.proof != "lmi"
    if r.certified:
        assert r.proof == "numerical enclosure" and "not a proof" in r.claim
        assert r.to_dict()["proof"] == "numerical enclosure"
    with pytest.raises(RuntimeError, match="declared degrees"):
        certify_family(lambda t: [[0.5 * t ** 2]], {"t": (0.0, 1.0)}, degrees={"t": 1})
    with pytest.raises(ValueError, match="degrees must be"):
        certify_family(lambda t: [[0.5 * t]], {"t": (0.0, 1.0)}, degrees={"s": 1})


def test_certify_family_bad_box():
    with pytest.raises(ValueError, match="box must be"):
        certify_family(lambda t: [[0.0]], {})
    with pytest.raises(ValueError, match=r"box\['t'\]"):
        certify_family(lambda t: [[0.0]], {"t": (1.0, 0.0)})


def test_near_marginal_stable_range_is_one_piece():
    """z^2 + 0.999998 + 1e-6 k (hypothesis found it): rho = sqrt(c0) within
    1e-6 of one over the whole range; Jury: one piece (-20, 2)."""
    A0 = np.array([[0.0, 1.0], [-0.999998, 0.0]])
    A1 = np.array([[0.0, 0.0], [-1e-6, 0.0]])
    s = family_gain_intervals((A0, A1), bounds=(-20.0, 20.0))
    assert len(s.intervals) == 1
    assert s.intervals[0][0] == -20.0
    assert s.intervals[0][1] == pytest.approx(2.0, abs=1e-8)
    t = loop_gain_intervals(control.tf([1e-6], [1.0, 0.0, 0.999998], 1.0), bounds=(-20.0, 20.0))
    assert len(t.intervals) == 1 and t.intervals[0][1] == pytest.approx(2.0, abs=1e-8)


def _companion_rho(den, num, k):
    """Spectral radius of den + k num (numpy companion eigenvalues)."""
    p = np.polyadd(np.asarray(den, float), k * np.asarray(num, float))
    return float(np.max(np.abs(np.roots(p))))


def test_open_loop_pair_just_outside_the_circle_is_not_stable_at_small_gains():
    """-1/((z - p)(z - conj p)(z - 0.5)), |p| = 1 + 1e-7 (audit2): the open
    loop is unstable, the pair enters the circle at k ~ 8.2e-8.  The pencil's
    polishing drops that crossing (Q varies over 1e-7 rad there); the piece
    was (0, 0.2011), unstable (radius 1 + 1e-7) at its bottom.  Reference:
    companion eigenvalues of den + k num and bisection on their radius."""
    r, th = 1 + 1e-7, 0.6454
    den = np.real(np.poly([r * np.exp(1j * th), r * np.exp(-1j * th), 0.5]))
    s = loop_gain_intervals(control.tf([-1.0], den, 1.0))
    a, b = 0.0, 1e-6                       # unstable at 0, stable at 1e-6
    assert _companion_rho(den, [-1.0], a) > 1 > _companion_rho(den, [-1.0], b)
    for _ in range(60):
        m = 0.5 * (a + b)
        a, b = (m, b) if _companion_rho(den, [-1.0], m) > 1 else (a, m)
    assert len(s.intervals) == 1 and s.closed == ((False, False),)
    assert s.intervals[0][0] == pytest.approx(a, abs=1e-12)
    assert s.intervals[0][1] == pytest.approx(0.2011407965, abs=1e-9)
    assert any(c.value == s.intervals[0][0] and c.boundary for c in s.crossings)


def test_zero_within_rounding_of_z_1_leaves_the_loop_stable():
    """(z - 1)(z - 0.1) / ((z - 0.5)(z + 0.3)) with the numerator's
    coefficients in floating point (L(1) = -8.3e-17, not 0): the closed loop
    (1 + k) z^2 - (0.2 + 1.1 k) z + 0.1 k - 0.15 is Jury-stable for every
    k >= 0 (its roots tend to 1 and 0.1 from inside).  The rounding puts a
    crossing near k ~ 1e16, and the sub-interval below it was decided at its
    arithmetic middle 2e15, where the radius is 1 - 1e-16: nothing was
    stable and loop_margins called the loop unstable (radius 0.686)."""
    num, den = [1.0, -1.1, 0.1], [1.0, -0.2, -0.15]
    L = control.tf(num, den, 0.01)
    s = loop_gain_intervals(L)
    assert s.intervals and s.intervals[0][0] == 0.0 and s.intervals[0][1] > 1e12
    for k in (1e-3, 1.0, 1e3, 1e6):
        assert _companion_rho(den, num, k) < 1 and s.contains(k)
    m = loop_margins(L)
    assert m.stable and m.spectral_radius == pytest.approx(_companion_rho(den, num, 1.0), abs=1e-12)
    assert m.gain_margin > 1e12


#: audit2: a loop whose closed loop has two roots near z = -1 (open-loop poles
#: -1.00000003 and -0.99964553) for k ~ 15-40: double-precision eigenvalues
#: scatter by 2e-7 there (the matrix, its transpose and a similarity of it)
_UNRESOLVED = dict(
    A=[[-2.474514734076098, -0.9741192615630914, -0.22454766236801815, -0.358380592788072, -2.789382907003261, -0.28943444292573306], [1.5500758992858577, 0.023435033878827675, 0.25136449247958675, -0.15805130973030085, 1.5104247313469932, 0.007126166890506249], [-2.638257915368318, 0.4185264111250949, 0.026052096966467694, -1.2331954247877106, -3.247386346529793, -1.3999353147678575], [0.2047041572745798, -0.6760564565028789, 0.10711741603117725, -0.8317289302805093, -1.49468754646759, -0.5047342627101272], [0.7117155796466857, 0.41791628569984934, 0.15770738632037448, 0.6701335792197385, 1.359458985431197, 0.44236857254057865], [-1.1776902802659925, 0.04131965050458899, -0.33635952230332383, -0.47416581488491466, -0.5811290601811745, -0.21647829792488915]],
    B=[3.0144540029852114, -0.9767105115916423, 1.6492625200113638, -1.4944211915357009, -0.5717085705302731, 0.34184247290082903],
    C=[92.20749254277924, 195.73550189065185, 120.4448170572205, 22.113480395842274, 333.4547869494352, -5.82923200361428],
    D=69.60352553727454)


def test_radius_unresolved_in_double_precision_is_not_certified():
    """The exact arithmetic of these matrices (mpmath, 50 digits) has the
    stable piece (34.96, 38.80); the eigenvalues (radius 1 +- 2e-7) gave
    (14.86, 27.44), unstable at k = 20 (radius 1 + 1.4e-8 in mpmath).  The
    result may not call that certified."""
    import mpmath as mp

    A, B, C, D = (np.array(_UNRESOLVED[k]) for k in "ABCD")
    n = A.shape[0]
    s = loop_gain_intervals(control.ss(A, B.reshape(n, 1), C.reshape(1, n), [[float(D)]], 1.0))

    def radius(k):  # closed loop A - k/(1 + kD) B C in 50 digits
        with mp.workdps(50):
            g = mp.mpf(k) / (1 + mp.mpf(k) * mp.mpf(float(D)))
            M = mp.matrix(A.tolist()) - g * mp.matrix(B.reshape(n, 1).tolist()) * mp.matrix(
                C.reshape(1, n).tolist())
            return float(max(abs(x) for x in mp.eig(M, left=False, right=False)) - 1)
    assert radius(20.0) > 0 and radius(36.0) < 0
    assert not s.certified and s.note.startswith("NOT certified")
    assert "not resolved in double precision" in s.note


#: audit2: |L| touches 1 (two crossovers 1.8e-8 rad apart near 0.78755 rad)
_TANGENT = dict(A=[[1.7902009975986397, -2.534877540793462, 1.7901961270191271, -0.9999965485432055], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]],
                B=[1.0, 0.0, 0.0, 0.0],
                C=[0.0, 0.0, 0.0, -1.3028459883882391e-08],
                D=0.0)

#: audit2: open-loop roots on the circle (k -> 0) and zeros within rounding
#: of it (k -> inf): the radius approaches one toward both ends of (0, 1e14)
_BOTH_ENDS = dict(A=[[-2.7579799406553005, -2.5592110349823405, -0.7938384486839708], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                  B=[1.0, 0.0, 0.0],
                  C=[-38.76639212290066, -36.02610447827704, 2.8422048708024175],
                  D=13.786299398016965)


def _ss(d, dt=1.0):
    A, B, C = (np.array(d[k], dtype=float) for k in "ABC")
    n = A.shape[0]
    return control.ss(A, B.reshape(n, 1), C.reshape(1, n), [[float(d["D"])]], dt)


def test_gain_crossovers_1e_8_rad_apart_are_not_lost():
    """|L| is above 1 only in a band of 1.8e-8 rad at a sharp resonance (its
    only two gain crossovers): Newton's steps from the pencil's nearly double
    root left the basin and the phase margin read inf.  Reference: the peak
    of |L| by a bounded search, the crossovers by brentq on |L| - 1 either
    side of it, the phase margin the smaller |angle(-L)| there."""
    from scipy.optimize import brentq, minimize_scalar

    L = _ss(_TANGENT)
    m = loop_margins(L)
    A, B, C = (np.array(_TANGENT[k], dtype=float) for k in "ABC")

    def resp(w):
        z = np.exp(1j * w)
        return complex(C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B)) + _TANGENT["D"]
    r = minimize_scalar(lambda w: -abs(resp(w)), bounds=(0.7875, 0.7876), method="bounded",
                        options=dict(xatol=1e-13))
    assert -r.fun > 1.0
    wc = [brentq(lambda w: abs(resp(w)) - 1.0, a, b, xtol=1e-15)
          for a, b in ((0.7875, r.x), (r.x, 0.7876))]
    assert 0 < wc[1] - wc[0] < 1e-7
    pms = [math.degrees(np.angle(-resp(w))) for w in wc]
    i = int(np.argmin(np.abs(pms)))
    assert m.stable and len(m.crossover_frequencies) == 2
    assert np.allclose(m.crossover_frequencies, wc, rtol=0, atol=1e-9)
    assert m.phase_margin_deg == pytest.approx(pms[i], abs=1e-4)     # 89.7532 deg
    assert m.delay_margin_s == pytest.approx(math.radians(pms[i]) / wc[i], rel=1e-5)


def test_radius_near_one_toward_both_ends_of_a_wide_sub_interval():
    """A 3-state loop stable for every k > 0 (radius 1 - 1.75e-4 at k = 1;
    1 - 6e-8 at 1e-9 and 1 - 1.8e-8 at 1e4): its only candidate is a rounding
    crossing at k ~ 1e14, and the sub-interval below it was tested at its
    middle (radius 1 - 1e-17): nothing stable, loop_margins said unstable.
    Reference: eigenvalues of A - B C / (1 + D)."""
    L = _ss(_BOTH_ENDS)
    A, B, C = (np.array(_BOTH_ENDS[k], dtype=float) for k in "ABC")
    rho1 = float(np.max(np.abs(np.linalg.eigvals(A - np.outer(B, C) / (1.0 + _BOTH_ENDS["D"])))))
    assert rho1 < 1.0
    m = loop_margins(L)
    assert m.stable and m.spectral_radius == pytest.approx(rho1, abs=1e-12)
    s = loop_gain_intervals(L)
    assert s.contains(1.0) and s.contains(1e-3) and s.contains(1e4)
    # the radius is within rounding of one toward the far end: not certified, and said
    assert not s.certified and not m.certified and m.note.startswith("NOT certified")


#: audit2: a biproper loop whose zeros lie within 1e-9 of the circle: unstable
#: from k = 1.87e6 (mpmath), the candidates miss that crossing
_FAR = dict(A=[[2.29378048935722, -0.9657483455687758, 0.5614052596481713],
               [2.055429938421103, 0.3833024628532252, -0.24340387414651407],
               [-1.2644770250541342, 1.9723169097001514, -0.8211564465618814]],
            B=[11.979593654947667, -0.7823512091163964, -7.846733573601621],
            C=[8.037703270963299, -8.861091987409797, 7.028001802773138],
            D=92.67130704666224)


def test_a_crossing_missed_at_a_large_gain_is_not_certified():
    """The set was (0, inf), certified, and loop_margins gave GM inf; the
    closed loop A - k/(1 + kD) B C in 50 digits has radius above one at
    k = 2e6 (its radius tends to that of the zeros, A - B C / D)."""
    import mpmath as mp

    L = _ss(_FAR, dt=0.001)
    s = loop_gain_intervals(L)
    A, B, C = (np.array(_FAR[k], dtype=float) for k in "ABC")
    with mp.workdps(50):
        k = mp.mpf(2e6)
        g = k / (1 + k * mp.mpf(_FAR["D"]))
        M = mp.matrix(A.tolist()) - g * mp.matrix(B.reshape(3, 1).tolist()) * mp.matrix(
            C.reshape(1, 3).tolist())
        assert max(abs(x) for x in mp.eig(M, left=False, right=False)) > 1
    assert s.contains(2e6)          # the reported set still claims it ...
    assert not s.certified          # ... and says it is not proved
    m = loop_margins(L)
    assert not m.certified and m.note.startswith("NOT certified")


def test_an_end_not_located_to_its_tolerance_is_not_certified():
    """c/(z - a), a = 1 - 3.3e-9, c = -5.2e-11: the closed-loop root a - k c
    reaches z = 1 at k* = (1 - a)/|c| = 63.5810461 (closed form), where the
    radius moves 5e-11 per unit of k, below the rounding of a radius near
    one: brentq's end came out 2e-8 (relative) above k*, past the stated
    1e-9.  The set must say that it is not proved."""
    a, c = 0.9999999966731551, -5.232447584187437e-11
    s = loop_gain_intervals(control.ss([[a]], [[1.0]], [[c]], [[0.0]], 0.001))
    k_star = (1.0 - a) / abs(c)
    assert s.intervals[0][0] == 0.0
    off = abs(s.intervals[0][1] - k_star) / k_star
    # certified only with the end within its tolerance (it is 2e-8 off today)
    assert (not s.certified and "not resolved in double precision" in s.note) or \
        off <= s.tolerance


def test_loop_margins_within_the_sets_tolerance_of_its_end_is_not_certified():
    # L = 2 (1 - 1e-11) / (z - 1): closed-loop root -1 + 2e-11 (by hand), stable,
    # gain margin 1 / (1 - 1e-11): inside the set's 1e-9 band of its end
    import control as ct

    from analysis.loops import loop_margins

    m = loop_margins(ct.tf([2.0 * (1 - 1e-11)], [1.0, -1.0], 0.01))
    assert m.stable and m.gain_margin == pytest.approx(1 / (1 - 1e-11), rel=1e-12)
    assert not m.certified and "not proved" in m.note
    m2 = loop_margins(ct.tf([0.5], [1.0, -1.0], 0.01))  # gain margin 4
    assert m2.stable and m2.certified
