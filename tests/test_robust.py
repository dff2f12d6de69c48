"""Robust k_d sets over operator boxes (analysis.robust).

References are independent of the box machinery: the exact point
D-decomposition (analysis.stable_kd_intervals at single operators) and dense
eigenvalue sampling, used as NECESSARY conditions (every operator of the box
must be stable on the robust set), and the worst operator's own boundary
(the robust boundary must be one of its crossings).
"""

import json
import math

import numpy as np
import pytest

from analysis import stable_kd_intervals
from analysis.robust import split_box

from _programs import program

#: Tick-rate path loop (N = 1): the Edge Theorem applies.
TICK = dict(sensor_period=1 / 300, sensor_latency=1 / 300)


def _point(**kw):
    return stable_kd_intervals("path", "human", **TICK, **kw)


def test_mass_box_worst_is_the_vertex_the_point_sets_give():
    # the point sets at the two vertices (exact D-decomposition): the robust
    # upper end is the smaller one, set by that vertex, and every interior
    # operator's set contains the robust set (dense sampling, necessary side)
    fixed = dict(arm_damping=6.45, arm_stiffness=135.0)
    s = _point(arm_mass=(0.5, 1.0), **fixed)
    assert s.method == "edge theorem" and s.certified
    assert s.box == {"arm_mass": (0.5, 1.0)}
    ends = [_point(arm_mass=m, **fixed).intervals[0][1] for m in (0.5, 1.0)]
    assert len(s.intervals) == 1 and s.intervals[0][0] == 0.0
    assert s.intervals[0][1] == pytest.approx(min(ends), abs=1e-8)
    (w,) = s.worst
    assert w["operator"]["arm_mass"] == 0.5 and w["end"] == "hi"
    for m in np.linspace(0.5, 1.0, 6):
        (lo, hi), = _point(arm_mass=float(m), **fixed).intervals
        assert lo <= s.intervals[0][0] and hi >= s.intervals[0][1] - 1e-8


def test_degenerate_range_is_the_point_result():
    a = _point(arm_mass=(0.8, 0.8), arm_damping=6.45, arm_stiffness=135.0)
    b = _point(arm_mass=0.8, arm_damping=6.45, arm_stiffness=135.0)
    assert a.method == b.method == "d-decomposition"
    assert a.intervals == b.intervals


def test_three_axis_box_against_sampled_operators():
    # necessary side: 40 random operators, each vertex, each stable on the
    # robust set (eigenvalues at points of it); tight side: the worst
    # operator has a crossing within the tolerance of the boundary
    box = dict(arm_mass=(0.5, 1.5), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0))
    s = _point(**box)
    assert s.certified and s.method == "edge theorem"
    assert len(s.intervals) == 1
    lo, hi = s.intervals[0]
    assert lo == 0.0 and 0.5 < hi < 0.7
    rng = np.random.default_rng(13)
    ops = [dict(arm_mass=m, arm_damping=b, arm_stiffness=k)
           for m in box["arm_mass"] for b in box["arm_damping"] for k in box["arm_stiffness"]]
    ops += [{k: float(rng.uniform(*r)) for k, r in box.items()} for _ in range(40)]
    import symbolic
    from models.params import paper_design

    d = paper_design("path", "human")
    d.pop("k_d")
    d.update(TICK)
    kds = np.linspace(lo, hi - 1e-6, 25)
    for op in ops:
        A = symbolic.plant_arrays("path", "human", kind="closed", k_d=kds, **d, **op).A
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0, op
    (w,) = s.worst
    wb = _point(**w["operator"])
    assert any(abs(c.value - hi) < 1e-7 for c in wb.crossings)


def test_box_with_an_unstable_vertex_is_empty():
    # arm_mass 3 kg: no stable k_d at all at (3, 2, 100) (point D-decomposition)
    assert _point(arm_mass=3.0, arm_damping=2.0, arm_stiffness=100.0).intervals == ()
    s = _point(arm_mass=(0.5, 3.0), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0))
    assert s.intervals == ()


def test_human_delay_range_enumerates_ticks():
    T = 1 / 300
    s = _point(arm_mass=(0.5, 1.0), human_delay=(44 * T, 46 * T))
    assert "enumeration" in s.method
    ends = [_point(arm_mass=m, human_delay=k * T).intervals for m in (0.5, 1.0)
            for k in (44, 45, 46)]
    his = [iv[0][1] for iv in ends]
    assert s.intervals[0][1] == pytest.approx(min(his), abs=1e-8)
    assert "human_delay" in s.worst[0]["operator"]


def test_lifted_loop_is_certified_by_branch_and_bound():
    # (tests/test_robust_bnb.py has the references; here the result's form)
    s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.0), arm_damping=6.45,
                            arm_stiffness=135.0)
    assert s.method == "branch and bound" and s.certified
    assert "NOT certified" not in s.note and "certified" in s.describe()
    d = s.to_dict()
    assert d["certified"] is True and d["box"] == {"arm_mass": [0.5, 1.0]}
    json.dumps(d)
    # necessary side: the set is inside each vertex's point set
    for m in (0.5, 1.0):
        p = stable_kd_intervals("path", "human", arm_mass=m, arm_damping=6.45,
                                arm_stiffness=135.0)
        for lo, hi in s.intervals:
            assert any(a <= lo and hi <= b for a, b in p.intervals)


def test_json_and_printout_carry_the_worst_operator():
    s = _point(arm_mass=(0.5, 1.0))
    d = json.loads(json.dumps(s.to_dict()))
    assert d["method"] == "edge theorem" and d["worst"][0]["operator"]["arm_mass"] == 0.5
    assert "for every operator in arm_mass 0.5:1" in s.describe()


@pytest.mark.parametrize("bad, err, word", [
    (dict(arm_mass=(3.0, 1.0)), ValueError, "arm_mass"),
    (dict(arm_mass=(0.5, math.inf)), ValueError, "arm_mass"),
    (dict(arm_mass=(0.5, 1.0, 2.0)), ValueError, "arm_mass"),
    (dict(c=(0.001, 0.004)), TypeError, "c="),
])
def test_bad_ranges_name_the_argument(bad, err, word):
    with pytest.raises(err, match=word):
        split_box(bad)


def test_box_needs_the_human():
    with pytest.raises(ValueError, match="user='human'"):
        stable_kd_intervals("path", "perfect", arm_mass=(0.5, 1.0))


def test_cli_range_matches_the_library(capsys):
    main = program("stable_kd.py").main
    assert main(["--task", "path", "--user", "human", "--sensor-period", str(1 / 300),
                 "--sensor-latency", str(1 / 300), "--arm-mass", "0.5:1.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    lib = _point(arm_mass=(0.5, 1.0))
    assert out["intervals"] == [list(iv) for iv in lib.intervals]
    assert out["box"] == {"arm_mass": [0.5, 1.0]} and out["certified"] is True
    assert out["worst"][0]["operator"]["arm_mass"] == 0.5


@pytest.mark.parametrize("value, word", [("3:1", "lo <= hi"), ("1:x", "LO:HI"),
                                         ("1:2:3", "LO:HI")])
def test_cli_bad_range_exits_2_naming_the_option(capsys, value, word):
    main = program("stable_kd.py").main
    with pytest.raises(SystemExit) as exc:
        main(["--task", "path", "--user", "human", "--arm-mass", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--arm-mass" in err and word in err


@pytest.mark.slow
def test_simulator_box_operators_never_destabilise_a_certified_design():
    # the nonlinear simulator (canonical straight path, tick-rate camera),
    # one run per operator: the 8 vertices and 3 random interior operators
    # of the box, at a k_d 0.03 inside the certified set, all decay by more
    # than 1e3 within 10 s; the worst operator 0.03 outside does not decay
    # (the law's |f| term holds it in a limit cycle near 1e-5 instead of
    # diverging).  Masses above ~0.6 kg are left out: there 1e-4 m is
    # outside the basin of the nonlinear law (M = 1 kg, B = 50, K = 100:
    # diverges from 1e-4 m at k_d 0.45-0.61, decays from 1e-5 m; the linear
    # model, stable to 0.657, holds at small amplitude:
    # tests/test_arm_amplitude.py).
    from models.simulate import simulate
    from models.users import HumanModel

    box = dict(arm_mass=(0.5, 0.6), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0))
    s = _point(**box)
    assert s.certified
    hi = s.intervals[0][1]
    rng = np.random.default_rng(7)
    ops = [(m, b, k) for m in box["arm_mass"] for b in box["arm_damping"]
           for k in box["arm_stiffness"]]
    ops += [tuple(float(rng.uniform(*box[a])) for a in box) for _ in range(3)]

    def decay(op, k_d):
        r = simulate("path", "human", canonical=True, human=HumanModel.canonical().with_arm(*op),
                     k_d=k_d, initial_error=1e-4, duration=10.0, divergence_bound=1.0,
                     progress=False, **TICK)
        e = np.abs(np.asarray(r.errors))
        return float(e[-300:].max() / 1e-4)

    for op in ops:
        assert decay(op, hi - 0.03) < 1e-3, op
    w = s.worst[0]["operator"]
    assert decay((w["arm_mass"], w["arm_damping"], w["arm_stiffness"]), hi + 0.03) > 1e-2


@pytest.mark.slow
def test_box_margins_are_the_worst_vertex_margins():
    # reference: the point margins (analysis.margins, eigenvalue-checked) at
    # the four vertices; the worst case of this box is at a vertex for the
    # gain margin (the robust set's boundary is set by the vertex 0.5, 2)
    from analysis import margins

    box = dict(arm_mass=(0.5, 1.0), arm_damping=(2.0, 50.0))
    m = margins("path", "human", k_d=0.3, **TICK, **box)
    assert m.certified and m.stable and m.sampled == 5
    # (the vertices without python-control's cross-check: no figure of it
    # is compared here; tests/test_margins.py checks it)
    pts = [margins("path", "human", k_d=0.3, **TICK, arm_mass=a, arm_damping=b,
                   python_control=False)
           for a in box["arm_mass"] for b in box["arm_damping"]]
    assert m.gain_margin == pytest.approx(min(p.gain_margin for p in pts), rel=1e-6)
    assert m.kd_max == pytest.approx(min(p.kd_max for p in pts), abs=1e-8)
    assert m.gain_margin_operator == {"arm_mass": 0.5, "arm_damping": 2.0}
    assert m.phase_margin_deg <= min(p.phase_margin_deg for p in pts) + 1e-9
    assert m.phase_margin_bounds[0] <= m.phase_margin_deg   # certified bracket
    # the disk margin: certified too (disc of gains), against the vertices'
    assert m.disk_margin <= min(p.disk_margin for p in pts) + 1e-9
    assert m.disk_margin_bounds[0] <= m.disk_margin and m.proved["disk_margin"]
    assert "not proved" not in m.note.lower()
    json.dumps(m.to_dict())


def test_gate_takes_toml_ranges(tmp_path):
    # a 2-element TOML array is a range; the gain-margin requirement is
    # decided by the robust set (certified), a phase-margin requirement over
    # a box by the certified bracket of analysis.robust_rotation
    from analysis.gate import check_design, load_designs

    f = tmp_path / "box.toml"
    f.write_text(
        "[[design]]\nname = 'box'\ntask = 'path'\nuser = 'human'\nk_d = 0.3\n"
        f"sensor_period = {1 / 300!r}\nsensor_latency = {1 / 300!r}\n"
        "arm_mass = [0.5, 1.0]\narm_damping = [2.0, 50.0]\n"
        "[design.requirements]\nmin_gain_margin = 3.5\n"
        "[[design]]\nname = 'box-pm'\ntask = 'path'\nuser = 'human'\nk_d = 0.3\n"
        f"sensor_period = {1 / 300!r}\nsensor_latency = {1 / 300!r}\n"
        "arm_mass = [0.5, 1.0]\n"
        "[design.requirements]\nmin_phase_margin_deg = 30.0\n"
        "[[design]]\nname = 'box-out'\ntask = 'path'\nuser = 'human'\nk_d = 0.63\n"
        f"sensor_period = {1 / 300!r}\nsensor_latency = {1 / 300!r}\n"
        "arm_mass = [0.5, 1.0]\n")
    d_ok, d_pm, d_out = load_designs(str(f)).designs
    assert d_ok.params["arm_mass"] == (0.5, 1.0)
    c = check_design(d_ok)
    assert c.passed and c.gain_margin == pytest.approx(3.8503857573, rel=1e-6)
    c = check_design(d_pm)   # certified worst phase margin ~61.6 deg >= 30
    assert c.passed          # (the not-proved case: tests/test_robust_rotation.py)
    c = check_design(d_out)  # 0.63 > 0.6238 (the 0.5 kg vertex's own boundary)
    assert not c.passed and "not stable for every operator" in c.failures[0]
    with pytest.raises(ValueError, match="arm_mass"):
        from analysis.gate import make_design

        make_design({"task": "path", "user": "human", "arm_mass": [1.0, 0.5]})


def test_fold_end_is_rechecked_one_tolerance_outside(monkeypatch):
    # a fold boundary of an edge curve found too low (here: every edge
    # curve's gain interval moved down by 3 %) is refuted by the exact test
    # one tolerance outside and moved out by bisection with the exact test,
    # back to the true end (the unpatched result, itself tight)
    from analysis import robust_edge

    box = dict(arm_mass=(0.5, 1.5), arm_damping=(2.0, 50.0))
    ref = _point(**box)
    ((_, hi_ref),) = ref.intervals
    orig = robust_edge._curve_sets

    def low(st, edges, *a, **k):
        return [(0.97 * glo, ghi, j, llo, lhi) for glo, ghi, j, llo, lhi in orig(st, edges, *a, **k)]

    monkeypatch.setattr(robust_edge, "_curve_sets", low)
    s = _point(**box)
    assert s.certified and len(s.intervals) == 1
    assert s.intervals[0][1] == pytest.approx(hi_ref, abs=2e-8)
    (w,) = s.worst
    own = _point(**w["operator"])
    assert any(abs(c.value - s.intervals[0][1]) < 1e-7 for c in own.crossings)


def test_margins_inside_the_end_tolerance_are_not_proved():
    # the robust set is proved with its ends moved in by its tolerance; a k_d
    # between hi - tolerance and hi is in no proved range (audit: it was
    # reported stable, certified and verified).  Reference: the set's own
    # tolerance; one tolerance further in, the same box is verified
    from analysis.robust import robust_margins

    box = dict(arm_mass=(0.5, 1.0), arm_damping=6.45, arm_stiffness=135.0)
    s = _point(**box)
    assert s.certified
    (lo, hi), = s.intervals
    inside = robust_margins("path", "human", k_d=hi - 2 * s.tolerance, certify_disk=False,
                            **TICK, **box)
    band = robust_margins("path", "human", k_d=hi - 0.5 * s.tolerance, certify_disk=False,
                          **TICK, **box)
    assert inside.stable and inside.certified and inside.verified
    assert band.stable and not band.certified and not band.verified
    assert "NOT proved" in band.note and not any(band.proved.values())
    assert band.to_dict()["certified"] is False


@pytest.mark.slow  # ~2 s idle: three brackets over five delays and ten point margins
def test_box_margins_over_many_delays_sample_few_and_bracket_all():
    # five delays: the point margins are sampled at the first, middle and
    # last delay and the worst operator's, while the certified brackets take
    # every delay; checked by analysis.margins at both vertices of EVERY delay
    # (the unsampled ones included): none is below the proved lower ends
    from analysis import margins

    T = 1 / 300
    m = margins("path", "human", k_d=0.3, **TICK, arm_mass=(0.5, 1.0),
                human_delay=(44 * T, 48 * T))
    assert m.certified and m.stable and all(m.proved.values())
    assert m.sampled <= 3 * 4
    for k in range(44, 49):
        for M in (0.5, 1.0):
            p = margins("path", "human", k_d=0.3, python_control=False, **TICK, arm_mass=M,
                        human_delay=k * T)
            assert p.phase_margin_deg >= m.phase_margin_bounds[0]
            assert p.delay_margin_s >= m.delay_margin_bounds[0]
            assert p.disk_margin >= m.disk_margin_bounds[0]
