"""Certified robust k_d sets of the lifted loop (analysis.robust_bnb).

References independent of the branch and bound: Jury's conditions on the
closed-form cubic of the pure-mass tick loop; the exact point
D-decomposition (plant pencils, analysis.robust._sampled_method and
stable_kd_intervals at single operators) on dense operator grids, used as the
necessary side (every sampled operator's crossings lie at or above the
certified boundary); plant eigenvalues.
"""

import json
import math

import numpy as np
import pytest

import symbolic
from analysis import robust, robust_bnb, stable_kd_intervals
from analysis.stability import StabilityWarning, _design

#: The lifted path/human loop of the paper (camera every 10 ticks).
EDGE = dict(arm_damping=2.0, arm_stiffness=100.0)


def _plant_rho(kd, **op):
    d = _design("path", "human", op, func="test", exclude=("k_d",))
    A = symbolic.plant_arrays("path", "human", kind="closed", k_d=np.atleast_1d(kd), **d).A
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


def test_pure_mass_tick_loop_against_jury():
    # servo delay, latency and human delay 0, a pure-mass arm: the tick loop
    # is the cubic z^2 (z - 1) + (T a + T h) z^2 + mu (z - 1)^2, mu = c c_tau M / T.
    # Jury (a0 = mu, a1 = -2 mu, a2 = Ta + Th - 1 + mu): p(1) > 0, p(-1) < 0,
    # 1 - a0^2 > |a0 a2 - a1|, i.e. T a + T h < min(2 - 4 mu, (1 - mu^2)/mu - 1 - mu).
    from _families import PURE_MASS_TICK, T

    d = _design("path", "human", PURE_MASS_TICK, func="test", exclude=("k_d",))
    pcs, ok, info, _ = robust_bnb.lifted_method("path", "human", d, ("arm_mass",),
                                                {"arm_mass": (0.5, 1.0)}, 1e-8)
    assert ok and info["undecided"] == []
    c, ct = d["c"], d["c_tau"]
    ta = T * c * (1 - ct) * d["force"] * d["error_scale"]   # T a per unit g
    th = T * c * ct * d["human_gain"]

    def bound(M):
        mu = c * ct * M / T
        return min(2 - 4 * mu, (1 - mu * mu) / mu - 1 - mu) - th

    g = min(bound(M) for M in np.linspace(0.5, 1.0, 501)) / ta
    (p,) = pcs
    assert p["lo"] == 0.0 and p["lo_closed"]
    assert p["hi"] == pytest.approx(g / (1 + g), abs=1e-8)
    assert p["worst_hi"] == {"arm_mass": 1.0}


def test_interior_worst_operator_on_the_lifted_loop():
    # the lifted path with the operator's arm over 0.5-1.5 kg (2 N s/m, 100 N/m):
    # the boundary is set inside the mass range (about 1.07 kg), below both
    # vertices, so the vertices alone would call (0.19304, 0.19330) stable
    s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.5), **EDGE)
    assert s.method == "branch and bound" and s.certified
    assert "NOT certified" not in s.describe()
    ((lo, hi),) = s.intervals
    assert lo == 0.0 and s.closed == ((True, False),)
    (w,) = s.worst
    m_w = w["operator"]["arm_mass"]
    assert 0.9 < m_w < 1.3 and w["k_d"] == hi
    d = _design("path", "human", EDGE, func="test", exclude=("k_d",))
    vert, _, _ = robust._sampled_method("path", "human", d, ("arm_mass",),
                                        {"arm_mass": (0.5, 1.5)}, n_grid=2)
    assert vert[0]["hi"] > hi + 1e-4
    # dense grid of exact point sets (necessary side, and tight to the grid's
    # own error: the crossing gain is quadratic about its interior minimum)
    dense, n, _ = robust._sampled_method("path", "human", d, ("arm_mass",),
                                         {"arm_mass": (0.95, 1.2)}, n_grid=26)
    assert n == 26
    assert hi <= dense[0]["hi"] + 1e-9
    assert dense[0]["hi"] - hi < 2e-6
    # the worst operator: its own exact set ends at hi, and it is unstable above
    own = stable_kd_intervals("path", "human", arm_mass=m_w, **EDGE)
    assert own.intervals[0][1] == pytest.approx(hi, abs=1e-9)
    assert _plant_rho(hi + 1e-4, arm_mass=m_w, **EDGE)[0] > 1.0
    # and operators of the box are stable inside the set (eigenvalues)
    rng = np.random.default_rng(7)
    kds = np.linspace(0.0, hi - 1e-6, 9)
    for m in list(rng.uniform(0.5, 1.5, 4)) + [0.5, 1.5, m_w]:
        assert np.all(_plant_rho(kds, arm_mass=float(m), **EDGE) < 1.0), m


def test_zero_exclusion_fails_where_a_crossing_lies():
    # a small operator cell around the worst operator: proved below its
    # crossing, refused once the gain range reaches over it
    d = _design("path", "human", EDGE, func="test", exclude=("k_d",))
    box = {"arm_mass": (1.05, 1.1)}
    fam = robust_bnb._Family("path", "human", d, ("arm_mass",), box)
    a, b = fam.at(np.zeros((1, 1)))
    xs = robust_bnb._point_crossings(a, b, 0.0, 1.0)
    g_x = xs[0][0]
    Ta, Tb, ea, eb = fam.sub(np.array([[-0.01]]), np.array([[0.01]]))
    cp = robust_bnb._cell_parts(Ta, Tb, ea, eb, 1, fam.k)
    assert robust_bnb._inner(cp, 0.0, 0.99 * g_x, fam.k)[0].all()
    assert not robust_bnb._inner(cp, 0.0, 1.001 * g_x, fam.k)[0].any()


def test_the_family_is_the_closed_form():
    # the Chebyshev interpolant of degree N per axis against
    # characteristic_coefficients at operators it was not built on
    box = {"arm_mass": (0.5, 3.0), "arm_damping": (2.0, 50.0), "human_gain": (100.0, 500.0)}
    d = _design("path", "human", {"arm_stiffness": 300.0}, func="test", exclude=("k_d",))
    fam = robust_bnb._Family("path", "human", d, tuple(box), box)
    # the tail of tiny coefficients (the delay line's) is carried as a bound
    K = fam.Ca.shape[-1]
    # packed on the total-degree simplex: C(10 + 3, 3) = 286 terms of degree <= 10
    assert fam.N == 10 and fam.Ca.shape[0] == 286 and fam.K_full == 48
    assert fam.tail_a + fam.tail_b < 1e-12
    rng = np.random.default_rng(3)
    for u in rng.uniform(-1, 1, size=(4, 3)):
        op = fam.operator(u)
        a, b = fam.at(u[None])
        for kd in (0.05, 0.2):
            g = kd / (1 - kd)
            ref = symbolic.characteristic_coefficients("path", "human", k_d=kd, **{**d, **op})
            assert np.max(np.abs(a[0] + g * b[0] - ref[:K])) < 1e-10
            assert np.abs(ref[K:]).sum() <= fam.tail_a + g * fam.tail_b


def test_packed_cell_tensors_are_the_change_of_variables():
    # a cell's packed Chebyshev tensor (total degree <= N, change of
    # variables along each axis) evaluated at scaled points v equals the
    # box's tensor at u = centre + radius v, and the box's at the operator
    # equals the closed form (the family's own evaluation)
    box = {"arm_mass": (0.5, 3.0), "arm_damping": (2.0, 50.0), "arm_stiffness": (100.0, 1000.0)}
    d = _design("path", "human", {}, func="test", exclude=("k_d",))
    fam = robust_bnb._Family("path", "human", d, tuple(box), box)
    lo, hi = np.array([[-0.3, 0.2, -1.0]]), np.array([[0.1, 0.9, -0.5]])
    Ta, Tb, ea, eb = fam.sub(lo, hi)
    rng = np.random.default_rng(11)
    v = rng.uniform(-1, 1, size=(5, 3))
    u = 0.5 * (lo + hi) + 0.5 * (hi - lo) * v
    deg = robust_bnb._simplex(fam.n1, 3)["deg"]
    W = np.ones((5, deg.shape[0]))
    for i in range(3):
        W *= robust_bnb._cheb_vander(v[:, i], fam.n1)[:, deg[:, i]]
    a_cell, b_cell = W @ Ta[0], W @ Tb[0]
    a_box, b_box = fam.at(u)
    assert np.max(np.abs(a_cell - a_box)) <= ea[0].sum() + 1e-13
    assert np.max(np.abs(b_cell - b_box)) <= eb[0].sum() + 1e-13
    for ui, ai, bi in zip(u, a_box, b_box):
        ref = symbolic.characteristic_coefficients("path", "human", k_d=0.2,
                                                   **{**d, **fam.operator(ui)})
        K = ai.size
        assert np.max(np.abs(ai + 0.25 * bi - ref[:K])) < 1e-10


def test_undecided_sub_boxes_are_not_certified(monkeypatch):
    monkeypatch.setattr(robust_bnb, "_MAX_CELLS", 1)
    with pytest.warns(StabilityWarning, match="NOT certified"):
        s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.5), **EDGE)
    assert s.method == "branch and bound" and not s.certified
    assert "NOT certified" in s.note and "NOT certified" in s.describe()
    assert "undecided" in s.note and "arm_mass" in s.note
    d = json.loads(json.dumps(s.to_dict()))
    assert d["certified"] is False


def test_controller_dynamics_use_the_tick_family_and_no_family_falls_back(monkeypatch):
    # with a force filter there is no closed form: the tick model's family
    # (analysis.robust_ctrl; references in tests/test_robust_ctrl.py)
    s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.0), force_filter_hz=10.0,
                            **EDGE)
    assert s.method == "branch and bound" and s.certified
    assert "tick model's determinants" in s.note

    def no_family(*args, **kwargs):
        raise robust_bnb.NoFamily("no family (test)")

    monkeypatch.setattr(robust_bnb, "lifted_method", no_family)
    s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.0), force_filter_hz=10.0,
                            **EDGE)
    assert s.method == "sampled operators" and not s.certified
    assert "NOT certified" in s.describe() and "no family (test)" in s.note


def test_human_delay_range_is_enumerated_on_the_lifted_loop():
    T = 1 / 300
    s = stable_kd_intervals("path", "human", arm_mass=(0.8, 1.0), human_delay=(44 * T, 45 * T),
                            **EDGE)
    assert s.certified and "branch and bound" in s.method and "enumeration" in s.method
    ends = [stable_kd_intervals("path", "human", arm_mass=m, human_delay=k * T,
                                **EDGE).intervals[0][1]
            for m in (0.8, 1.0) for k in (44, 45)]
    assert s.intervals[0][1] <= min(ends) + 1e-9
    assert "human_delay" in s.worst[0]["operator"]


@pytest.mark.slow
def test_three_parameter_box_of_the_lifted_loop():
    # issue 13's box on the paper's lifted path/human loop: certified, the
    # worst operator interior in mass on the low-damping, low-stiffness edge;
    # necessary side: a 3 x 3 x 3 grid and 12 random operators (exact point
    # sets) all reach at least the certified boundary
    box = dict(arm_mass=(0.5, 1.5), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0))
    s = stable_kd_intervals("path", "human", **box)
    assert s.method == "branch and bound" and s.certified
    ((lo, hi),) = s.intervals
    (w,) = s.worst
    op = w["operator"]
    assert 0.9 < op["arm_mass"] < 1.3 and op["arm_damping"] == 2.0
    assert op["arm_stiffness"] == 100.0
    d = _design("path", "human", {}, func="test", exclude=("k_d",))
    grid, _, _ = robust._sampled_method("path", "human", d, tuple(box), box, n_grid=3)
    assert hi <= grid[0]["hi"] + 1e-9
    rng = np.random.default_rng(11)
    for _ in range(12):
        r = {k: float(rng.uniform(*v)) for k, v in box.items()}
        assert stable_kd_intervals("path", "human", **r).intervals[0][1] >= hi - 1e-9
    own = stable_kd_intervals("path", "human", **op)
    assert own.intervals[0][1] == pytest.approx(hi, abs=1e-9)
    assert math.isfinite(hi) and 0.19 < hi < 0.1935


@pytest.mark.slow
def test_four_parameter_box_with_the_human_gain():
    # arm and corrective gain over a box (4 axes): certified, and every
    # vertex's exact point set reaches the boundary
    box = dict(arm_mass=(0.5, 1.0), arm_damping=(5.0, 40.0), arm_stiffness=(150.0, 1200.0),
               human_gain=(280.0, 420.0))
    s = stable_kd_intervals("path", "human", **box)
    assert s.method == "branch and bound" and s.certified
    ((lo, hi),) = s.intervals
    d = _design("path", "human", {}, func="test", exclude=("k_d",))
    grid, n, _ = robust._sampled_method("path", "human", d, tuple(box), box, n_grid=2)
    assert n == 16 and hi <= grid[0]["hi"] + 1e-9
    (w,) = s.worst
    own = stable_kd_intervals("path", "human", **w["operator"])
    assert own.intervals[0][1] == pytest.approx(hi, abs=1e-9)


@pytest.mark.slow  # ~2 s idle: three Edge Theorem runs beside the branch and bound
def test_delay_range_common_pieces_equal_the_edge_theorem_per_delay():
    # a human-delay range on the tick-rate loop (the Edge Theorem applies to
    # each delay alone): the branch and bound over the common candidate with
    # every delay's family against the intersection of the per-delay Edge
    # Theorem sets (an independent certified method, robust_edge) and the
    # vertices' exact point sets
    from analysis.robust_edge import _edge_method, _edge_structure

    T = 1 / 300
    kw = dict(sensor_period=T, sensor_latency=T, arm_damping=2.0)
    box = {"arm_mass": (0.5, 1.0), "human_gain": (150.0, 600.0)}
    s = stable_kd_intervals("path", "human", human_delay=(44 * T, 46 * T), **kw, **box)
    assert s.certified and s.method == "branch and bound + enumeration"
    assert "3 delays enumerated" in s.note
    d = _design("path", "human", kw, func="test", exclude=("k_d",))
    his = []
    for k in range(44, 47):
        dk = dict(d, human_delay=k * T)
        st = _edge_structure("path", "human", dk, tuple(box), box)
        pcs, ok = _edge_method("path", "human", dk, tuple(box), box, st, 1e-8)
        assert ok
        his.append(pcs[0]["hi"])
    ((lo, hi),) = s.intervals
    assert hi == pytest.approx(min(his), abs=2 * s.tolerance)
    (w,) = s.worst
    k_w = round(w["operator"]["human_delay"] / T)
    assert his[k_w - 44] == min(his)
    own = stable_kd_intervals("path", "human", **{**kw, **w["operator"]})
    assert own.intervals[0][1] == pytest.approx(hi, abs=1e-9)


@pytest.mark.slow  # ~3 s idle: a 4-axis lifted branch and bound (~100 cells) and 16 vertices
def test_filtered_four_axis_box_with_the_human_gain_is_certified():
    # the arm box and the corrective gain (150-600 N/m) with a force filter
    # (the tick-model family, 4 axes): certified with the end proved to 2e-8
    # from the estimated allowance, to 5.12e-6 from the bounded one (audit13:
    # the end tolerance grows until |p| at the worst operator is 4 times the
    # rigorous allowance; at most robust_bnb._TOL_MAX); against the vertices'
    # exact point sets and the worst operator's eigenvalues either side of the end
    box = dict(arm_mass=(0.5, 3.0), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0),
               human_gain=(150.0, 600.0))
    kw = dict(force=2.0, force_filter_hz=50.3728)
    s = stable_kd_intervals("path", "human", **kw, **box)
    assert s.certified and s.method == "branch and bound" and s.tolerance <= robust_bnb._TOL_MAX
    ((lo, hi),) = s.intervals
    (w,) = s.worst
    assert w["operator"] == {"arm_mass": 3.0, "arm_damping": 50.0, "arm_stiffness": 1000.0,
                             "human_gain": 600.0}
    own = stable_kd_intervals("path", "human", **kw, **w["operator"])
    assert own.intervals[0][1] == pytest.approx(hi, abs=1e-9)
    d = _design("path", "human", kw, func="test", exclude=("k_d",))
    grid, n, _ = robust._sampled_method("path", "human", d, tuple(box), box, n_grid=2)
    assert n == 16 and hi <= grid[0]["hi"] + 1e-9

    def rho(kd):
        A = symbolic.plant_arrays("path", "human", kind="closed", k_d=kd,
                                  **{**d, **w["operator"]}).A
        return np.max(np.abs(np.linalg.eigvals(A)))

    assert rho(hi - 1e-6) < 1.0 < rho(hi + 1e-6)
