"""Gain maps over an operator box (analysis.boxmap, scripts/gain_map.py LO:HI).

References: closed-loop eigenvalues of symbolic.plant_arrays at the box's
vertices and at random interior operators (numpy, independent of the map's
batched routes), the point map (a degenerate box), and the robust k_d set
of analysis.robust at each column (tested against point sets in
tests/test_robust.py).
"""

import json
import os

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from _programs import run_program  # noqa: E402

from analysis import stable_kd_intervals  # noqa: E402
from analysis.gainmap import gain_map  # noqa: E402
from analysis.plotting import plot_gain_map  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Tick-rate path loop (Edge Theorem), a 2-tick human delay (a few states: quick).
TICK = dict(sensor_period=1 / 300, sensor_latency=1 / 300, human_delay=2 / 300)
BOX = dict(arm_mass=(0.5, 1.0), arm_stiffness=(100.0, 1000.0))
AXES = dict(x=("force", 1.0, 4.0, 4), y=("k_d", 0.0, 0.8, 9))


def _rho(k_d, force, **op):
    import symbolic
    from models.params import paper_design

    kw = dict(paper_design("path", "human"), **TICK, **op)
    kw.update(k_d=float(k_d), force=float(force))
    A = symbolic.plant_arrays("path", "human", kind="closed", **kw).A
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@pytest.fixture(scope="module")
def box_map():
    return gain_map("path", "human", arm_damping=6.45, **AXES, **TICK, **BOX)


def test_degenerate_box_map_is_the_point_map():
    a = gain_map("path", "human", arm_mass=(0.7, 0.7), **AXES, **TICK)
    b = gain_map("path", "human", arm_mass=0.7, **AXES, **TICK)
    assert a.box is None and b.box is None and a.certified is None
    assert np.array_equal(a.spectral_radius, b.spectral_radius)
    assert a.boundary == b.boundary


def test_box_map_cells_are_the_worst_vertex_and_stable_for_interior_operators(box_map):
    m = box_map
    assert m.box == BOX and m.certified is True and "certified" in m.box_note
    assert m.stable.any() and (~m.stable).any()
    rng = np.random.default_rng(11)
    verts = [dict(arm_mass=a, arm_stiffness=k) for a in BOX["arm_mass"]
             for k in BOX["arm_stiffness"]]
    inner = [dict(arm_mass=float(rng.uniform(*BOX["arm_mass"])),
                  arm_stiffness=float(rng.uniform(*BOX["arm_stiffness"]))) for _ in range(2)]
    for i, kd in enumerate(m.y):
        for j, F in enumerate(m.x):
            rv = [_rho(kd, F, arm_damping=6.45, **op) for op in verts]
            # the cell is the worst over the samples: at least every vertex's radius
            assert m.spectral_radius[i, j] >= max(rv) - 1e-9
            if m.stable[i, j]:  # certified: every operator of the box is stable
                for op in verts + inner:
                    assert _rho(kd, F, arm_damping=6.45, **op) < 1.0, (kd, F, op)


def test_box_map_boundary_is_the_robust_set_at_each_column(box_map):
    m = box_map
    assert len(m.boundary) == m.x.size
    for (xv, pieces), F in zip(m.boundary, m.x):
        s = stable_kd_intervals("path", "human", force=float(F), arm_damping=6.45,
                                **TICK, **BOX)
        assert xv == F and pieces == tuple(s.intervals) and s.certified
    js = m.boundary_dict()
    json.dumps(js)
    assert js["box"] == {k: list(v) for k, v in BOX.items()} and js["certified"] is True
    art = plot_gain_map(m)
    assert "certified" in art["ax"].get_title() and "arm_mass 0.5:1" in art["ax"].get_title()
    assert "box" in art["boundary"][0].get_label()
    plt.close("all")


def test_sampled_box_map_is_not_certified_and_a_non_kd_axis_has_no_robust_set(monkeypatch):
    # a loop without a checked polynomial family (made so here): the robust
    # sets are of sampled operators (analysis.robust), and the map says so
    from analysis import robust_bnb

    def no_family(*a, **k):
        raise robust_bnb.NoFamily("no family (test)")

    monkeypatch.setattr(robust_bnb, "lifted_method", no_family)
    m = gain_map("path", "human", x=("force", 1.0, 4.0, 2), y=("k_d", 0.0, 0.3, 3),
                 arm_mass=(0.5, 1.0), force_filter_hz=10.0)
    assert m.certified is False and "NOT certified" in m.box_note
    # so no stable cell is proved for the box (audit5: fails when an
    # uncertified column's set is taken as a proof); stable cells exist
    st, pr = np.asarray(m.stable), np.asarray(m.proved)
    assert st.any() and not (st & pr).any()
    assert "NOT certified" in m.boundary_method
    m2 = gain_map("path", "human", x=("force", 1.0, 4.0, 2), y=("human_gain", 100, 500, 2),
                  arm_mass=(0.5, 1.0), **TICK)
    assert m2.certified is False and m2.boundary == ()
    assert "not available over an operator box" in m2.boundary_method
    art = plot_gain_map(m2)
    assert "NOT certified" in art["ax"].get_title()
    plt.close("all")


def test_box_map_bad_input_names_the_argument():
    with pytest.raises(TypeError, match="'arm_mass' is a map axis"):
        gain_map("path", "human", x=("arm_mass", 0.5, 1.0, 2), y=("k_d", 0.0, 0.3, 2),
                 arm_mass=(0.5, 1.0))
    with pytest.raises(ValueError, match="arm_mass"):
        gain_map("path", "human", **AXES, arm_mass=(1.0, 0.5))
    with pytest.raises(ValueError, match="user='human'"):
        gain_map("path", "perfect", **AXES, arm_mass=(0.5, 1.0))


@pytest.mark.slow
def test_gain_map_cli_box(tmp_path):
    # in this process (tests/_programs.py; tests/test_gainmap.py's
    # test_gain_map_script_runs_from_the_command_line starts the program in a
    # new interpreter)
    r = run_program("gain_map.py", "--task", "path", "--user", "human", "--x", "force",
                    "1", "4", "3", "--y", "k_d", "0", "0.8", "5",
                    "--sensor-period", repr(1 / 300), "--sensor-latency", repr(1 / 300),
                    "--human-delay", repr(2 / 300), "--arm-mass", "0.5:1",
                    "--out", str(tmp_path), "--json", "--no-progress")
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    assert js["box"] == {"arm_mass": [0.5, 1.0]} and js["certified"] is True
    s = stable_kd_intervals("path", "human", force=1.0, **TICK, arm_mass=(0.5, 1.0))
    assert js["boundary"][0]["pieces"] == [list(p) for p in s.intervals]
    assert (tmp_path / "gain_map_path_human.png").stat().st_size > 10_000
    bad = run_program("gain_map.py", "--task", "path", "--user", "human",
                      "--arm-stiffness", "5:1", "--out", str(tmp_path))
    assert bad.returncode == 2 and "--arm-stiffness" in bad.stderr
    assert "0 <= lo <= hi" in bad.stderr


def test_box_map_proofs_per_cell(box_map):
    # a stable cell is proved only inside the certified robust set by more
    # than its tolerance; an unstable one where a vertex is unstable (the
    # reference: that vertex's eigenvalues, far from 1 where proved)
    m = box_map
    verts = [dict(arm_mass=a, arm_stiffness=k) for a in BOX["arm_mass"]
             for k in BOX["arm_stiffness"]]
    n_ps = n_pu = 0
    for i, kd in enumerate(m.y):
        for j, F in enumerate(m.x):
            if not m.proved[i, j]:
                continue
            rv = [_rho(kd, F, arm_damping=6.45, **op) for op in verts]
            if m.stable[i, j]:
                n_ps += 1
                assert max(rv) < 1.0
                assert any(lo + 1e-8 < kd < hi - 1e-8 or (lo == 0.0 == kd < hi)
                           for lo, hi in m.boundary[j][1])
            else:
                n_pu += 1
                assert max(rv) > 1.0
    assert n_ps and n_pu  # both kinds occur: the test is not vacuous
    assert m.n_not_proved == int(np.count_nonzero(~m.proved))
    assert f"{m.n_not_proved} of {m.proved.size} cells not proved" in m.box_note
    assert "over the box" in m.method
    assert m.boundary_dict()["not_proved"]["count"] == m.n_not_proved
