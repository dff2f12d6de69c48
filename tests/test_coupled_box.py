"""Operator boxes on coupled m x m fixtures (analysis/coupled_box.py).

References: the closed loop's eigenvalues (``fixture_mimo_arrays``,
``kind="closed"``, assembled apart from the broken loop the exact sets come
from, and apart from the determinants the certificate's family is built
from) at the box's vertices and at random interior operators; the scalar
path's certified box set where the fixture reduces to it (a point: three
decoupled copies of the path's loop).  The helix design is the cheap
tick-rate one (camera every tick, operator delay 2 ticks: 16 states a
component), so that each exact set costs a fraction of a second.
"""

import warnings

import numpy as np
import pytest

from analysis import margins, stable_kd_intervals
from analysis.coupled import check_plant
from analysis.coupled_box import structure
from analysis.stability import StabilityWarning
from models.fixtures import Helix, Point
from models.params import paper_design
from symbolic.fixture_mimo import fixture_mimo_arrays

SMALL = dict(sensor_period=1 / 300, sensor_latency=1 / 300, human_delay=2 / 300)
BOX = dict(arm_stiffness=(100.0, 1000.0))  # one axis: the certificate in ~1 s


@pytest.fixture(scope="module")
def helix():
    return Helix()


@pytest.fixture(scope="module")
def box_set(helix):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        return stable_kd_intervals(helix, "human", **SMALL, **BOX)


def _rho(fx, kd, op):
    d = paper_design(fx, "human")
    d.update(SMALL, **op)
    d.pop("k_d")
    A = fixture_mimo_arrays(fx, "human", kind="closed", k_d=np.asarray(kd), **d).A
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


def test_tick_rate_box_set_is_certified_against_eigenvalues(helix, box_set):
    s = box_set
    assert s.certified and s.method == "branch and bound (m x m loop, gain axis)"
    assert "NOT" not in s.note and "certified for every operator" in s.note
    assert s.to_dict()["certified"] is True
    # audit13: the family's evaluation rounding bounded (verified determinants)
    # for the closed-loop matrices as computed
    assert s.rounding == "computed" and "not for their own float64 construction" in s.note
    (lo, hi), = s.intervals
    assert lo == 0.0 and 0.1 < hi < 0.99
    (w,) = s.worst
    assert w["k_d"] == hi and set(w["operator"]) == set(BOX)
    # every vertex and random interior operators are stable inside (closed-loop
    # eigenvalues, not the crossings the set comes from)
    kds = np.linspace(0.01, hi - 1e-6, 12)
    for k_ in BOX["arm_stiffness"]:
        assert np.all(_rho(helix, kds, dict(arm_stiffness=k_)) < 1)
    rng = np.random.default_rng(5)
    for k_ in rng.uniform(100, 1000, 8):
        assert np.all(_rho(helix, kds[::2], dict(arm_stiffness=k_)) < 1)
    # the worst operator is a real counterexample just outside the end
    assert _rho(helix, [hi - 1e-7], w["operator"])[0] < 1 < _rho(helix, [hi + 1e-7],
                                                                  w["operator"])[0]


def test_lifted_box_set_is_the_sampled_intersection_not_certified(helix):
    lift = dict(sensor_period=2 / 300, sensor_latency=2 / 300, human_delay=2 / 300)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        s = stable_kd_intervals(helix, "human", **lift, arm_mass=(0.5, 1.5))
    assert not s.certified and s.method == "sampled operators (m x m loop)"
    assert "NOT certified" in s.note and "rank 2" in s.note and "tick rate only" in s.note
    assert "NOT certified" in s.describe()
    (lo, hi), = s.intervals
    (w,) = s.worst
    d = paper_design(helix, "human")
    d.update(lift, **w["operator"])
    d.pop("k_d")
    A = fixture_mimo_arrays(helix, "human", kind="closed",
                            k_d=np.array([hi - 1e-7, hi + 1e-7]), **d).A
    r_in, r_out = np.max(np.abs(np.linalg.eigvals(A)), axis=-1)
    assert r_in < 1 < r_out  # the upper bound is a real operator's crossing


def test_box_margins_take_the_robust_set(helix, box_set):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        m = margins(helix, "human", k_d=0.3, **SMALL, **BOX)
    hi = box_set.intervals[0][1]
    assert m.stable and m.certified and m.verified
    assert m.gain_margin == pytest.approx((hi / (1 - hi)) / (0.3 / 0.7), rel=1e-12)
    # the phase and delay margins: sampled (the rotation axis needs the scalar family)
    assert "not proved" in m.note and m.proved["phase_margin_deg"] is False


def test_structure_names_what_holds(helix):
    d = paper_design(helix, "human")
    d.update(SMALL, arm_mass=1.0)
    sk = structure(helix, "human", d)
    assert sk["m"] == 2 and sk["operator_rank"] == 2
    assert sk["commutator"] > 1e-9 and not sk["decouples"]  # the curvature's anisotropy
    sp = structure(Point(), "human", dict(paper_design("point", "human"), **SMALL))
    assert sp["operator_rank"] == 3 and sp["decouples"]  # B = beta I: channels


def test_point_box_is_the_path_box():
    # a point's loop is three decoupled copies of the path's: the scalar
    # route, certified, equal to the path's box set
    kw = dict(sensor_period=1 / 300, sensor_latency=1 / 300, arm_mass=(0.5, 1.5))
    a = stable_kd_intervals(Point(), "human", **kw)
    b = stable_kd_intervals("path", "human", **kw)
    assert a.certified and b.certified and a.method == b.method
    np.testing.assert_allclose(np.array(a.intervals), np.array(b.intervals), rtol=1e-12)


def test_check_plant_takes_a_box_and_names_a_bad_range(helix):
    d = paper_design(helix, "human")
    d.update(SMALL, **BOX)
    d.pop("k_d")
    assert check_plant(helix, "human", k_d=0.1, **d) is None
    with pytest.raises(ValueError, match="arm_mass"):
        check_plant(helix, "human", k_d=0.1, **dict(d, arm_mass=(1.5, 0.5)))


# --------------------------------------------------------------------------
# the other scans of a coupled fixture, and the batch label
# --------------------------------------------------------------------------
def test_error_scale_scan_is_certified_and_matches_the_kd_set(helix):
    # the error scale multiplies the fixture's loop gain as g does: the
    # boundary s* at k_d satisfies g(k_d) s* = g(k*) s_0, k* the k_d set's
    # end at the nominal s_0 (an independent route: the k_d set)
    from analysis import stable_intervals

    kd = 0.1
    s0 = paper_design(helix, "perfect")["error_scale"]
    kstar = stable_kd_intervals(helix, "perfect").intervals[0][1]
    st = stable_intervals("error_scale", helix, "perfect", k_d=kd)
    assert st.certified and "affine in error_scale" in st.note
    (lo, hi), = st.intervals
    g = kd / (1 - kd)
    assert hi == pytest.approx(s0 * (kstar / (1 - kstar)) / g, rel=1e-8)


def test_tick_rate_human_gain_scan_is_certified(helix):
    from analysis import stable_intervals

    st = stable_intervals("human_gain", helix, "human", k_d=0.1, **SMALL)
    assert st.certified and st.method in ("kronecker", "structured")
    hi = st.intervals[0][1]
    d = paper_design(helix, "human")
    d.update(SMALL, k_d=0.1)
    d.pop("human_gain")
    A = fixture_mimo_arrays(helix, "human", human_gain=np.array([hi * (1 - 1e-7),
                                                                 hi * (1 + 1e-7)]), **d).A
    r_in, r_out = np.max(np.abs(np.linalg.eigvals(A)), axis=-1)
    assert r_in < 1 < r_out


def test_force_scan_stays_the_grid_and_says_why(helix):
    from analysis import stable_intervals

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        st = stable_intervals("force", helix, "perfect", k_d=0.1, bounds=(0.5, 6.0),
                              grid_size=101)
    assert not st.certified and st.method == "grid+brentq"
    assert "not affine in force" in st.note and "NOT certified" in st.note


def test_batch_on_a_coupled_fixture_names_its_method(helix):
    from analysis import stable_kd_intervals_batch

    b = stable_kd_intervals_batch(helix, "perfect", force=np.array([1.0, 2.0]))
    assert b.method.startswith("per point, m x m loop") and "d-decomposition" not in b.method
    assert b.fallback.all() and b.n_fallback == 2 and b.certified.all()
    for F, got in zip((1.0, 2.0), b.intervals):
        assert got == stable_kd_intervals(helix, "perfect", force=F).intervals


# --------------------------------------------------------------------------
# the branch and bound with the gain as an axis (analysis/coupled_bnb.py)
# --------------------------------------------------------------------------
def _crossings(helix, d):
    from analysis.coupled import coupled_kd_intervals

    def cr(op):
        s = coupled_kd_intervals(helix, "human", {**d, **op})
        return [a for a, _ in s.intervals if a > 0] + [b for _, b in s.intervals if b < 1]
    return cr


def test_family_of_too_low_degree_is_refused(helix):
    # total degree 1 cannot hold the m = 2 loop's (degree 2 in the gain and in
    # the operator): the interpolant misses the closed loop's coefficients
    from analysis.coupled_bnb import _CoupledFamily
    from analysis.robust_bnb import NoFamily

    d = paper_design(helix, "human")
    d.update(SMALL)
    d.pop("k_d")
    with pytest.raises(NoFamily, match="misses the closed loop"):
        _CoupledFamily(helix, "human", d, ("arm_stiffness",), BOX, (0.0, 1.0), 1)


@pytest.mark.slow  # the branch and bound of a cut piece: ~6 s at load 14
def test_a_too_long_candidate_is_cut_to_the_robust_end(helix):
    # the candidate from the 100 N/m vertex alone reaches past the robust end;
    # the counterexamples cut it at the 1000 N/m vertex's exact crossing (an
    # independent exact set) and the rest is proved
    from analysis.coupled_bnb import certify_box_piece

    d = paper_design(helix, "human")
    d.update(SMALL)
    d.pop("k_d")
    cr = _crossings(helix, d)
    (long_end,), (true_end,) = cr(dict(arm_stiffness=100.0)), cr(dict(arm_stiffness=1000.0))
    assert long_end > true_end
    r = certify_box_piece(helix, "human", d, ("arm_stiffness",), BOX,
                          dict(lo=0.0, hi=long_end, lo_closed=True, worst_lo=None,
                               worst_hi=dict(arm_stiffness=100.0)), 1e-8, 4, cr)
    assert r["certified"] and r["counterexamples"] >= 1
    assert r["hi"] == pytest.approx(true_end, abs=1e-12)
    assert r["worst_hi"] == {"arm_stiffness": 1000.0}
