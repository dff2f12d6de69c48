"""Controller design over an operator box (recommend_controller with ranges),
its trade-off, the recommend.py command line and TOML designs with ranges.

References, none from the code under test:
* numpy eigenvalues of symbolic.plant_arrays at the box's operators (vertices
  and random interior ones) for stability and for the gain margin (the loop
  gain g = k_d / (1 - k_d) scaled by the margin);
* the point design (analysis.recommend_kd for one operator) at the operator
  that binds the box design: equal ``k_d``;
* the least cost: a slightly cheaper setting admits no k_d meeting the gain
  margin for every operator of the box (eigenvalues on a k_d grid).

The case is the tick-rate path (camera read every servo tick, 2-tick human
delay: a 14-state loop) with a heavy arm, 2.5-3 kg, 2 N s/m, 1000 N/m, that
no k_d stabilises without a virtual mass (the Edge Theorem certifies its box
sets with the virtual mass).
"""

import json
import math
import os

import numpy as np
import pytest

import symbolic
from analysis.controller_design import recommend_controller
from analysis.design import recommend_kd
from models.params import paper_design

from _programs import program

T = 1 / 300
TICK = dict(sensor_period=T, sensor_latency=T, human_delay=2 * T, arm_damping=2.0,
            arm_stiffness=1000.0)
TICK_ARGS = ["--sensor-period", repr(T), "--sensor-latency", repr(T),
             "--human-delay", repr(2 * T), "--arm-damping", "2", "--arm-stiffness", "1000"]
BOX = dict(arm_mass=(2.5, 3.0))
FORCES = (1.0, 4.0)
SEARCH = dict(n_values=3, n_forces=2, force_range=FORCES, min_phase_margin_deg=None)


def _rho(k_d, force, **kw):
    p = dict(paper_design("path", "human"), **TICK)
    p.update(kw, k_d=k_d, force=force)
    A = symbolic.plant_arrays("path", "human", kind="closed", **p).A
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _kd(g):
    return g / (1.0 + g)


@pytest.fixture(scope="module")
def mass_design():
    return recommend_controller("path", "human", virtual_mass=(0.5, 8.0), **SEARCH,
                                **TICK, **BOX)


def test_box_design_is_stable_with_its_gain_margin_at_every_operator(mass_design):
    r = mass_design
    assert r.certified and r.proved and r.verdict() == "PROVED"
    assert r.proof["gain_margin"] == "certified" and r.proof["stable_kd"] == "certified"
    d = r.design
    m_v, k = r.recommended, d.k_d
    g = k / (1 - k)
    rng = np.random.default_rng(3)
    masses = [2.5, 3.0, 2.75, *rng.uniform(2.5, 3.0, 2)]
    for m in masses:
        for F in FORCES:
            assert _rho(k, F, arm_mass=m, virtual_mass=m_v) < 1.0
            # two-sided gain margin 2: stable at g / 2 and (just below) 2 g
            assert _rho(_kd(g / 2), F, arm_mass=m, virtual_mass=m_v) < 1.0
            assert _rho(_kd(2 * g * (1 - 1e-6)), F, arm_mass=m, virtual_mass=m_v) < 1.0
    # the binding operator at its force loses stability at 2 g (the margin is 2)
    w = d.worst_operator["gain_margin"]
    assert d.binding == "gain margin" and w["how"] == "certified"
    assert w["value"] == pytest.approx(2.0, rel=1e-9)
    assert _rho(_kd(2 * g * (1 + 1e-6)), w["force"], virtual_mass=m_v,
                **w["operator"]) > 1.0


def test_box_design_equals_the_point_design_at_the_binding_operator(mass_design):
    # the box design sits on the binding operator's gain-margin limit: half the
    # upper end (in g) of that operator's exact point set at the worst force
    # (stable_kd_intervals at a point: D-decomposition); the point design at that
    # operator has the same limit (its settling objective, set by that operator
    # alone, may choose less: at 2.5 kg the error settles fastest inside the piece)
    from analysis import stable_kd_intervals

    r = mass_design
    w = r.design.worst_operator["gain_margin"]
    assert r.design.binding == "gain margin"
    hi = min(stable_kd_intervals("path", "human", force=F, virtual_mass=r.recommended,
                                 **dict(TICK, **w["operator"])).intervals[0][1]
             for F in FORCES)
    assert r.design.k_d == pytest.approx(_kd(hi / (1 - hi) / 2.0), rel=1e-9)
    point = recommend_kd("path", "human", force_range=FORCES, n_forces=2,
                         min_phase_margin_deg=None, virtual_mass=r.recommended,
                         **dict(TICK, **w["operator"]))
    assert point.feasible and point.k_d <= r.design.k_d * (1 + 1e-9)
    assert point.gain_margin >= 2.0 * (1 - 1e-9)


def test_recommended_mass_is_the_least_cost_one(mass_design):
    """The recommended virtual mass is the feasible end of the located boundary
    (rel 1e-4); 1 % less mass (cheaper) admits no k_d with gain margin 2 at both
    forces for the box's heavy vertex by eigenvalues on a k_d grid, the
    recommended mass admits the design."""
    r = mass_design
    assert len(r.boundaries) == 1
    b = r.boundaries[0]
    assert r.recommended == pytest.approx(b, rel=2e-4) and r.recommended >= b
    assert r.recommended_cost == min(1 / c["admittance_ratio"] for c in r.scan
                                     if c["feasible"])
    less = 0.99 * b

    def meets(k, m_v, m):
        g = k / (1 - k)
        return all(_rho(_kd(f * g), F, arm_mass=m, virtual_mass=m_v) < 1.0
                   for F in FORCES for f in (0.5, 1.0, 2.0))

    grid = np.linspace(0.01, 0.6, 119)
    assert not any(meets(k, less, 2.5) and meets(k, less, 3.0) for k in grid)
    assert meets(r.design.k_d * (1 - 1e-6), r.recommended, 2.5)


def test_result_json_describe_and_the_tradeoff(mass_design, tmp_path):
    from analysis.tradeoff import ControllerTradeoff, plot_controller_tradeoff

    r = mass_design
    d = json.loads(json.dumps(r.to_dict()))
    assert d["proved"] is True and d["box"] == {"arm_mass": [2.5, 3.0]}
    assert d["design"]["k_d"] == r.design.k_d and d["design"]["proved"] is True
    assert d["recommended"] == r.recommended and len(d["scan"]) == len(r.scan)
    assert [s["value"] for s in d["scan"]] == sorted(s["value"] for s in d["scan"])
    text = r.describe()
    assert text.startswith("PROVED: virtual_mass = ") and "(certified)" in text
    assert "phase margin" in text and "(sampled)" in text
    t = ControllerTradeoff("path", "human", (r,), 0, 0.08, r.certified, dict(r.box))
    rows = t.rows()
    assert len(rows) == len(r.scan)
    for row, s in zip(rows, r.scan):
        assert row["kd_max_gm"] == max((p[1] for p in s["kd_pieces"]), default=None)
    assert t.csv_text().count("\n") == len(rows) + 1
    fig = plot_controller_tradeoff(t)
    assert len(fig.axes) == 2 and "certified" in fig._suptitle.get_text()
    fig.savefig(tmp_path / "t.png")


def test_not_certified_box_is_labelled_in_object_json_and_printout():
    """A force filter on the same loop: no checked closed form for the box, so
    the sets are of sampled operators and every label says so."""
    r = recommend_controller("path", "human", force_filter_hz=(2.0, 20.0), n_values=2,
                             full_design=False, n_forces=1, force_range=(4.0, 4.0),
                             **TICK, arm_mass=(2.5, 2.6))
    if r.certified:  # the box route proves it (helper boxctrl's module)
        assert r.proof["stable_kd"] == "certified"
        return
    assert r.proof["feasibility (stability, gain margin)"] == "NOT certified"
    assert not r.proved and r.verdict() != "PROVED"
    assert r.describe().startswith("NOT proved")
    assert "NOT proved" in r.table() and json.loads(json.dumps(r.to_dict()))[
        "certified"] is False


def test_recommend_cli_box_design_json_is_the_library_result(mass_design, capsys, tmp_path):
    args = ["--task", "path", "--user", "human", *TICK_ARGS, "--arm-mass", "2.5:3",
            "--virtual-mass", "0.5:8", "--n-values", "3", "--n-forces", "2",
            "--force-range", "1:4", "--min-phase-margin-deg", "-1", "--json",
            "--out", str(tmp_path / "o")]
    assert program("recommend.py").main(args) == 0
    out = json.loads(capsys.readouterr().out)
    res = out["result"]
    assert out["verdict"] == "PROVED" and res["best"] == "virtual_mass"
    (d,) = res["designs"]
    assert d["recommended"] == pytest.approx(mass_design.recommended, rel=1e-12)
    assert d["design"]["k_d"] == pytest.approx(mass_design.design.k_d, rel=1e-12)
    files = sorted(os.listdir(tmp_path / "o"))
    assert files == ["recommend_path_human.csv", "recommend_path_human.json",
                     "recommend_path_human.manifest.json", "recommend_path_human.png"]
    # --replot redraws the figure from the saved JSON, the same bytes
    assert program("recommend.py").main(["--replot", str(tmp_path / "o" / "recommend_path_human.json"),
                               "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "recommend_path_human.png").read_bytes() == \
        (tmp_path / "o" / "recommend_path_human.png").read_bytes()


def test_recommend_cli_no_design_and_bad_ranges_exit_codes(capsys):
    base = ["--task", "path", "--user", "human", *TICK_ARGS, "--arm-mass", "2.5:3",
            "--n-values", "2", "--n-forces", "2", "--force-range", "1:4",
            "--min-phase-margin-deg", "-1"]
    # masses far too small: no k_d for the 3 kg arm (NO DESIGN, exit 1)
    assert program("recommend.py").main(base + ["--virtual-mass", "0.01:0.1"]) == 1
    assert capsys.readouterr().out.startswith("NO DESIGN")
    for bad, opt in ((["--virtual-mass", "0:1"], "--virtual-mass"),
                     (["--force-filter-hz", "5:2"], "--force-filter-hz"),
                     (["--force", "2"], "--force")):
        with pytest.raises(SystemExit) as exc:
            program("recommend.py").main(base + bad)
        assert exc.value.code == 2
        assert opt in capsys.readouterr().err


def test_toml_design_with_ranges_in_the_gate_and_recommend(tmp_path, capsys):
    """A [[design]] with a controller range is a search in the margin gate (pass
    only when proved) and in recommend.py --design; invalid ranges are refused
    naming the key."""
    from analysis.gate import (GATE_VALUES, DesignFileError, check_designs,
                               load_designs)

    f = tmp_path / "d.toml"
    f.write_text(f"""
[requirements]
min_gain_margin = 2.0

[[design]]
name = "heavy arm, virtual mass"
task = "path"
user = "human"
sensor_period = {T!r}
sensor_latency = {T!r}
human_delay = {2 * T!r}
arm_damping = 2.0
arm_stiffness = 1000.0
arm_mass = [2.5, 3.0]
force = 2.0
virtual_mass = [0.5, 8.0]
""")
    (c,) = check_designs(load_designs(f))
    ref = recommend_controller("path", "human", virtual_mass=(0.5, 8.0),
                               n_values=GATE_VALUES, min_phase_margin_deg=None,
                               **TICK, **BOX)
    assert c.passed and c.designed["value"] == pytest.approx(ref.recommended, rel=1e-12)
    assert c.designed["k_d"] == pytest.approx(ref.design.k_d, rel=1e-12)
    assert c.gain_margin == pytest.approx(ref.design.gain_margin, rel=1e-12)
    assert program("recommend.py").main(["--design", str(f), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["designs"][0]["result"]["designs"][0]["recommended"] == pytest.approx(
        ref.recommended, rel=1e-3)  # 7 grid values there
    for extra, key in (("force_filter_hz = [1.0, 2.0]", "force_filter_hz"),
                       ("k_d = 0.2", "k_d"), ):
        g = tmp_path / "bad.toml"
        g.write_text(f.read_text() + extra + "\n")
        with pytest.raises(DesignFileError, match=key):
            load_designs(g)
    g.write_text(f.read_text().replace("[0.5, 8.0]", "[8.0, 0.5]"))
    with pytest.raises(DesignFileError, match="virtual_mass"):
        load_designs(g)


@pytest.mark.slow
def test_box_design_with_phase_margin_refines_and_is_proved():
    """With a phase margin the least-cost mass is refined between the failed
    boundary end and the next feasible value, each a full design; the phase
    margin is proved by the certified bracket at the design's k_d
    (analysis.robust_rotation: the design aims 0.2 % above the requirement at
    the sampled operators), so the result is PROVED; the point design at the
    phase margin's operator has a k_d within that 0.2 % of PM above it."""
    r = recommend_controller("path", "human", virtual_mass=(0.5, 8.0), n_values=3,
                             n_forces=2, force_range=FORCES, min_phase_margin_deg=45.0,
                             **TICK, **BOX)
    assert r.verdict() == "PROVED" and r.proof["phase_margin_deg"] == "certified"
    tried = r.candidates
    assert not tried[0]["feasible"] and tried[0]["value"] < r.recommended
    assert all(t["feasible"] == (t["value"] >= r.recommended) for t in tried)
    d = r.design
    w = d.worst_operator["phase_margin_deg"]
    assert d.binding == "phase margin"
    point = recommend_kd("path", "human", force_range=FORCES, n_forces=2,
                         min_phase_margin_deg=45.0, virtual_mass=r.recommended,
                         **dict(TICK, **w["operator"]))
    assert point.k_d * (1 - 5e-3) < d.k_d < point.k_d
    assert math.isclose(w["value"], 45.0 * 1.002, rel_tol=1e-6)
    assert 45.0 <= w["lower_bound"] <= w["value"]


@pytest.mark.slow
def test_simulator_confirms_the_box_design_at_a_corner_and_the_worst_operator(mass_design):
    """The canonical nonlinear simulator (straight path, operator with the arm,
    the same virtual mass; an independent implementation) at the design's
    setting: at the box's heavy corner the design's k_d decays at the linear
    rate ln rho per tick (rel 2 %); at the operator that sets the robust set's
    upper end (force 4 N), 2 % below that end decays and 2 % above grows.  Four
    3 s runs, about 0.7 s each."""
    from analysis import stable_kd_intervals
    from models.simulate import simulate
    from models.users import HumanModel

    r = mass_design
    m_v = r.recommended
    s = stable_kd_intervals("path", "human", force=4.0, virtual_mass=m_v, **TICK, **BOX)
    (lo, hi), = s.intervals
    worst = next(w["operator"]["arm_mass"] for w in s.worst if w["end"] == "hi")

    def rate(k, m):
        run = simulate("path", "human", canonical=True, force=4.0, k_d=k,
                       human=HumanModel.canonical().with_arm(m, 2.0, 1000.0),
                       initial_error=1e-7, duration=3.0, record_stride=1,
                       divergence_bound=1.0, progress=False, virtual_mass=m_v,
                       sensor_period=T, sensor_latency=T, human_delay=2 * T)
        e = np.abs(np.asarray(run.errors).reshape(-1))
        n = e.size
        a, b = np.log(e[n // 2:n // 2 + 60].max()), np.log(e[-60:].max())
        return (b - a) / (n - n // 2 - 60)

    k = r.design.k_d
    for m in (3.0, worst):
        assert rate(k, m) == pytest.approx(math.log(_rho(k, 4.0, arm_mass=m,
                                                         virtual_mass=m_v)), rel=0.02)
    assert rate(0.98 * hi, worst) < 0.0 < rate(1.02 * hi, worst)


def test_given_kd_design_is_the_least_mass_meeting_its_margins_at_that_kd(capsys):
    """k_d held at 0.25: the recommended virtual mass is the least one at which
    0.25 has gain margin 2 both ways at both forces for every operator (by
    eigenvalues at the vertices and the centre); 1 % less mass fails at a
    vertex.  The command line gives the same setting (--k-d)."""
    r = recommend_controller("path", "human", virtual_mass=(0.5, 8.0), k_d=0.25,
                             **SEARCH, **TICK, **BOX)
    d = r.design
    assert r.verdict() == "PROVED" and d.k_d == 0.25 and d.binding == "given k_d"
    g = 0.25 / 0.75

    def ok(m_v, m):
        return all(_rho(_kd(f * g), F, arm_mass=m, virtual_mass=m_v) < 1.0
                   for F in FORCES for f in (0.5 * (1 + 1e-6), 1.0, 2.0 * (1 - 1e-6)))

    assert all(ok(r.recommended, m) for m in (2.5, 2.75, 3.0))
    assert not all(ok(0.99 * r.recommended, m) for m in (2.5, 3.0))
    assert d.gain_margin == pytest.approx(min(
        m.gain_margin for m in d.margins), rel=1e-12)
    args = ["--task", "path", "--user", "human", *TICK_ARGS, "--arm-mass", "2.5:3",
            "--virtual-mass", "0.5:8", "--k-d", "0.25", "--n-values", "3",
            "--n-forces", "2", "--force-range", "1:4", "--min-phase-margin-deg", "-1",
            "--json"]
    assert program("recommend.py").main(args) == 0
    out = json.loads(capsys.readouterr().out)["result"]["designs"][0]
    assert out["recommended"] == pytest.approx(r.recommended, rel=1e-12)
    assert out["design"]["k_d"] == 0.25
    with pytest.raises(SystemExit) as exc:
        program("recommend.py").main(["--task", "path", "--user", "human", "--k-d", "0.1"])
    assert exc.value.code == 2 and "--k-d" in capsys.readouterr().err
