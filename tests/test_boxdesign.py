"""recommend_kd over an operator box (analysis.boxdesign).

References are independent of the box machinery: the point design
(analysis.recommend_kd at one operator), closed-loop eigenvalues of
symbolic.plant_arrays along the gain (the gain margin is the factor on
g = k_d/(1 - k_d) to the first spectral radius >= 1), and the loop's
frequency response C (zI - A)^-1 B + D from the loop's own state space (the
phase margin, at gain crossovers found on a dense grid and refined by brentq).
"""

import json
import math

import numpy as np
import pytest

from analysis import recommend_kd
from analysis.boxdesign import RobustKdDesign, sampled_operators

#: Tick-rate path loop (N = 1; the Edge Theorem applies), a 2-tick human delay (a
#: loop of a few states: quick).
TICK = dict(sensor_period=1 / 300, sensor_latency=1 / 300, human_delay=2 / 300)


def _kw(k_d, force, op):
    from models.params import paper_design

    return dict(paper_design("path", "human"), **TICK, **op, k_d=float(k_d),
                force=float(force))


def _rho(k_d, force, **op):
    import symbolic

    A = symbolic.plant_arrays("path", "human", kind="closed", **_kw(k_d, force, op)).A
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _gain_margin_by_eigenvalues(k_d, force, hi=10.0, **op):
    """Smallest factor f > 1 on g with rho(f g) >= 1 (grid, then bisection)."""
    g = k_d / (1 - k_d)
    fs = np.geomspace(1.0 + 1e-9, hi, 60)
    prev = 1.0
    for f in fs:
        if _rho(f * g / (1 + f * g), force, **op) >= 1.0:
            a, b = prev, f
            for _ in range(40):
                m = 0.5 * (a + b)
                if _rho(m * g / (1 + m * g), force, **op) >= 1.0:
                    b = m
                else:
                    a = m
            return 0.5 * (a + b)
        prev = f
    return math.inf


def _phase_margin_by_response(k_d, force, **op):
    """Smallest |PM| (deg) over the gain crossovers of the loop's own state space."""
    from scipy.optimize import brentq

    import symbolic

    pa = symbolic.plant_arrays("path", "human", kind="loop", **_kw(k_d, force, op))
    n = pa.A.shape[-1]

    def L(w):
        z = np.exp(1j * w)
        return complex((pa.C @ np.linalg.solve(z * np.eye(n) - pa.A, pa.B) + pa.D)[0, 0])

    w = np.geomspace(1e-4, np.pi - 1e-6, 3000)
    mag = np.array([abs(L(x)) for x in w]) - 1.0
    pms = []
    for i in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        wc = brentq(lambda x: abs(L(x)) - 1.0, w[i], w[i + 1], xtol=1e-13)
        pm = 180.0 + math.degrees(np.angle(L(wc)))
        pms.append((pm + 180.0) % 360.0 - 180.0)
    return min(pms, key=abs)


def test_sampled_operators_are_the_vertices_and_centre_with_every_delay():
    ops = sampled_operators(dict(servo_period=0.01), {"arm_mass": (0.5, 1.0),
                                                      "human_delay": (0.02, 0.04)})
    assert len(ops) == (2 + 1) * 3
    assert {o["arm_mass"] for o in ops} == {0.5, 0.75, 1.0}
    assert sorted({round(o["human_delay"], 12) for o in ops}) == [0.02, 0.03, 0.04]


def test_box_design_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="arm_mass"):
        recommend_kd("path", "human", arm_mass=(1.0, 0.5))
    with pytest.raises(TypeError, match=r"c=\(0.001, 0.004\): only"):
        recommend_kd("path", "human", c=(0.001, 0.004))
    with pytest.raises(ValueError, match="user='human'"):
        recommend_kd("path", "perfect", arm_mass=(0.5, 1.0))
    with pytest.raises(ValueError, match="n_forces"):
        recommend_kd("path", "human", arm_mass=(0.5, 1.0), n_forces=1)


def test_degenerate_box_is_the_point_design():
    kw = dict(arm_damping=6.45, arm_stiffness=135.0, min_phase_margin_deg=None,
              n_forces=2, **TICK)
    a = recommend_kd("path", "human", arm_mass=(0.5, 0.5), **kw)
    b = recommend_kd("path", "human", arm_mass=0.5, **kw)
    assert type(a) is type(b) and not isinstance(a, RobustKdDesign)
    assert a.k_d == b.k_d and a.binding == b.binding


def test_certified_box_gain_margin_holds_at_vertices_and_interior_by_eigenvalues():
    # tick-rate loop: the robust sets are certified (Edge Theorem), so the
    # worst gain margin holds for every operator of the box; checked by
    # eigenvalues at every vertex and at random interior operators, at both
    # grid forces, and the reported worst operator attains it
    box = dict(arm_mass=(0.5, 1.0), arm_stiffness=(100.0, 1000.0))
    d = recommend_kd("path", "human", min_phase_margin_deg=None, n_forces=2,
                     arm_damping=6.45, **TICK, **box)
    assert isinstance(d, RobustKdDesign)
    assert d.feasible and d.certified and d.proved and d.binding == "gain margin"
    w = d.worst_operator["gain_margin"]
    assert w["how"] == "certified" and d.gain_margin == pytest.approx(2.0, rel=1e-7)
    rng = np.random.default_rng(3)
    ops = [dict(arm_mass=m, arm_stiffness=k) for m in (0.5, 1.0) for k in (100.0, 1000.0)]
    ops += [dict(arm_mass=float(rng.uniform(0.5, 1.0)),
                 arm_stiffness=float(rng.uniform(100, 1000))) for _ in range(4)]
    for op in ops:
        for F in d.forces:
            gm = _gain_margin_by_eigenvalues(d.k_d, F, arm_damping=6.45, **op)
            assert gm >= d.gain_margin * (1 - 1e-6), (op, F, gm)
    gm_w = _gain_margin_by_eigenvalues(d.k_d, w["force"], arm_damping=6.45, **w["operator"])
    assert gm_w == pytest.approx(d.gain_margin, rel=1e-6)
    js = d.to_dict()
    json.dumps(js)
    assert js["proved"] and js["worst_operator"]["gain_margin"]["how"] == "certified"
    assert "PROVED for every operator" in d.describe()


@pytest.mark.slow
def test_box_phase_margin_is_certified_by_the_brackets_and_the_frequency_response():
    # the phase margin requirement over a box is proved by the certified
    # bracket (analysis.robust_rotation) at the design's k_d: the design
    # aims 0.2 % above the requirement at the sampled operators so that the
    # 0.1 % bracket proves it; checked here by the loop's own frequency
    # response at every sampled operator and at interior ones
    box = dict(arm_mass=(0.5, 1.0))
    d = recommend_kd("path", "human", min_phase_margin_deg=45.0, n_forces=2,
                     arm_damping=2.0, **TICK, **box)
    assert d.feasible and d.certified and d.proved
    assert d.binding == "phase margin"
    w = d.worst_operator["phase_margin_deg"]
    assert w["how"] == "certified" and 45.0 <= w["lower_bound"] <= w["value"]
    assert w["value"] == pytest.approx(45.0 * 1.002, abs=1e-4)
    pms = {}
    for op in d.operators:
        for F in d.forces:
            pms[(op["arm_mass"], F)] = _phase_margin_by_response(d.k_d, F, arm_damping=2.0,
                                                                 **op)
    assert min(pms.values()) == pytest.approx(d.phase_margin_deg, abs=1e-4)
    assert min(pms, key=pms.get) == (w["operator"]["arm_mass"], w["force"])
    for M in (0.61, 0.87):   # interior operators: above the proved bound
        assert _phase_margin_by_response(d.k_d, w["force"], arm_damping=2.0,
                                         arm_mass=M) >= w["lower_bound"]
    # the 1 kg vertex sets it: the point design there is 0.2 % of PM above
    p = recommend_kd("path", "human", arm_mass=1.0, arm_damping=2.0, n_forces=2, **TICK)
    assert p.binding == "phase margin" and p.k_d * (1 - 5e-3) < d.k_d < p.k_d
    assert "PROVED" in d.describe() and "certified brackets" in d.note
    assert d.to_dict()["proved"]


@pytest.mark.slow
def test_lifted_box_design_says_not_certified(monkeypatch):
    # a loop without a checked polynomial family (made so here; the filtered
    # lifted loop is certified by analysis.robust_ctrl): sampled robust sets
    from analysis import robust_bnb

    def no_family(*a, **k):
        raise robust_bnb.NoFamily("no family (test)")

    monkeypatch.setattr(robust_bnb, "lifted_method", no_family)
    d = recommend_kd("path", "human", arm_mass=(0.5, 1.0), min_phase_margin_deg=None,
                     n_forces=2, force_filter_hz=10.0)
    assert d.feasible and not d.certified and not d.proved
    assert d.worst_operator["gain_margin"]["how"] == "NOT certified"
    assert "NOT certified" in d.note and "NOT proved" in d.describe()
    assert not d.to_dict()["certified"]


def test_box_design_and_map_refuse_too_much_work_naming_it():
    from analysis.boxdesign import MAX_PAIRS
    from analysis.gainmap import MAX_CELLS, gain_map

    box = dict(arm_mass=(0.5, 1.0), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0),
               human_gain=(100.0, 500.0), human_delay=(0.05, 0.2))  # 17 x 46 operators
    with pytest.raises(ValueError, match=f"at most {MAX_PAIRS}"):
        recommend_kd("path", "human", n_forces=9, **box)
    with pytest.raises(ValueError, match=f"at most {MAX_CELLS}"):
        gain_map("path", "human", x=("force", 1.0, 4.0, 400), y=("k_d", 0.0, 0.3, 400),
                 **box)
