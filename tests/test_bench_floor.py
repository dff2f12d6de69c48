"""The benchmark's ``floor`` object (bench.bench_maps.map_floor) and the
stage profile it reads (analysis.polyprofile).

Contract checks, no timing assertion beyond the profile's own bookkeeping:
the stage times of one profiled map add up to that map's CPU time (the
stages cover the map), and the floor, a lower bound of the kernels' work
priced at numpy's measured costs, is no slower than the map itself.
"""

import math
import time

import numpy as np
import pytest

from analysis import polyprofile
from analysis.gainmap import gain_map
from bench.bench_maps import SKIPPABLE, _targets, map_floor, numpy_costs, paper_map_axes, \
    paper_map_spacing


@pytest.fixture(scope="module")
def costs():
    c = numpy_costs()
    return c, c


def _map_cpu(task, n):
    x, y = paper_map_axes(task, "human", n)
    sp = paper_map_spacing(task, "human")
    gain_map(task, "human", x=x[:3] + (4,), y=y[:3] + (4,), boundary=False, y_spacing=sp)
    best = math.inf
    for _ in range(2):
        c0 = time.process_time()
        gain_map(task, "human", x=x, y=y, boundary=False, y_spacing=sp)
        best = min(best, time.process_time() - c0)
    return x, y, sp, best


def test_floor_of_the_rcm_human_map(costs):
    # 40 x 40 cells of the README job's rcm/human map (logit k_d axis): the
    # delay-line route, whose first pass, ring's shape (starts, polish,
    # certificate), ring starts, cluster polish and crossings count all run
    # on it
    x, y, sp, cpu = _map_cpu("rcm", 40)
    f = map_floor("rcm", "human", x, y, sp, cpu, repeat=2, costs=costs)
    st = f["stages"]
    for name in ("first pass", "shape starts", "shape polish", "shape certificate",
                 "count: crossings", "cluster polish", "coefficients", "paper point"):
        assert name in st, name
        assert st[name]["cpu_ms"] >= 0 and st[name]["cells"] > 0
    assert st["first pass"]["cells"] == 1600  # every cell
    # the stages cover the profiled map's time (exclusive times: no double count)
    assert abs(f["stages_cpu_ms"] - f["map_cpu_ms"]) <= 0.2 * f["map_cpu_ms"]
    # priced work: counted where the kernels count it, skippable stages out
    for name, s in st.items():
        assert s["required"] == (name not in SKIPPABLE)
        if not s["required"]:
            assert s["floor_ms"] == 0.0
        else:  # priced work, never above the stage's measured time
            assert s["floor_ms"] == min(s["priced_ms"], s["cpu_ms"])
    assert st["count: crossings"]["numpy_calls"] > 0 and st["count: crossings"]["work"]
    assert f["numpy_floor_ms"] == pytest.approx(
        sum(s["floor_ms"] for s in st.values()), rel=1e-9)
    # the counted work priced at the measured costs is below the map's own
    # time (the counts are lower bounds: an inflated count would exceed it),
    # so the floor is an upper bound of the rate
    priced = sum(s["priced_ms"] for s in st.values() if s["required"])
    assert priced < f["map_cpu_ms"]
    assert f["numpy_floor_cells_per_s"] >= 1600 / cpu
    assert f["numpy_floor_cells_per_s"] == pytest.approx(1600 / (1e-3 * f["numpy_floor_ms"]))
    assert f["bound"].startswith("rcm/human: '") and "numpy floor" in f["bound"]
    for key in ("call_us", "c_ns", "r_ns", "f_ns", "a_ns", "fft_ns"):
        assert 0 < f["numpy_costs"][key] < 1e4, key


def test_profile_is_off_by_default_and_leaves_answers_unchanged():
    x, y = paper_map_axes("rcm", "human", 12)
    sp = paper_map_spacing("rcm", "human")
    assert not polyprofile.active()
    assert polyprofile.stage("x") is polyprofile.stage("y")  # the shared no-op
    plain = gain_map("rcm", "human", x=x, y=y, boundary=False, y_spacing=sp)
    with polyprofile.profiled() as rec:
        assert polyprofile.active()
        prof = gain_map("rcm", "human", x=x, y=y, boundary=False, y_spacing=sp)
    assert not polyprofile.active()
    assert rec.stages and not rec.stack
    np.testing.assert_array_equal(plain.spectral_radius, prof.spectral_radius)


def test_recorder_exclusive_times():
    # nested stages: the outer keeps only its own time, cells add up
    with polyprofile.profiled() as rec:
        with polyprofile.stage("outer", 3):
            with polyprofile.stage("inner", 2) as s:
                s.add_cells(1)
                c0 = time.process_time()
                while time.process_time() - c0 < 0.02:
                    pass
                polyprofile.work("r", 10, 2)
    o, i = rec.stages["outer"], rec.stages["inner"]
    assert i["cpu_s"] >= 0.019 and o["cpu_s"] < 0.01
    assert i["cells"] == 3 and o["cells"] == 3
    assert i["work"]["r"] == 10 and i["calls"] == 2 and o["calls"] == 0


def test_targets_state_a_ratio_the_floor_cannot_reach():
    # the perfect maps' figures of the session-14 bench: map 8.19e6 cells/s,
    # numpy floor 4.7e7, control 8386 cells/s, eigvals 1.44e6 cells/s
    fl = {"numpy_floor_cells_per_s": 4.7e7, "bound": "rcm/perfect: 'table' ..."}
    _targets(fl, 8.19e6, 1.44e6, 8386.0)
    assert fl["needed_cells_per_s_vs_control"] == pytest.approx(8.386e6)
    assert fl["needed_cells_per_s_vs_eigvals"] == pytest.approx(1.44e8)
    assert fl["reached_vs_control"] is False and fl["floor_reaches_vs_control"] is True
    assert fl["reached_vs_eigvals"] is False and fl["floor_reaches_vs_eigvals"] is False
    # the bound names the unreachable ratio with its numbers (1.44e8 / 4.7e7 = 3.1)
    assert fl["bound"].startswith("rcm/perfect: 'table' ...; 100x batched eigvals")
    assert "1.44e+08 cells/s, 3.1x the numpy floor 4.7e+07" in fl["bound"]
    assert "python-control" not in fl["bound"]  # reachable: no clause
    fl = {"numpy_floor_cells_per_s": 3.0e8, "bound": "b"}
    _targets(fl, 2.0e8, 1.44e6, 8386.0)
    assert fl["bound"] == "b" and fl["reached_vs_control"] and fl["reached_vs_eigvals"]


def test_targets_state_what_bounds_a_missed_ratio():
    # a ratio the floor reaches but the map misses (the README rcm/human
    # map's figures: map 27.5 ms CPU for 40 000 cells, 1.45e6 cells/s, floor
    # 7.5 ms; control 2240 cells/s): the CPU budget (40000 / 2.24e6 = 17.9
    # ms) and the measured required stages that exceed it
    st = {"first pass": {"cpu_ms": 11.1, "required": True},
          "shape starts": {"cpu_ms": 2.1, "required": True},
          "cluster stage": {"cpu_ms": 1.2, "required": False},
          "shape polish": {"cpu_ms": 2.3, "required": True},
          "count: crossings": {"cpu_ms": 2.0, "required": True},
          "cluster polish": {"cpu_ms": 2.7, "required": True}}
    fl = {"numpy_floor_cells_per_s": 5.3e6, "bound": "rcm/human: 'first pass' ...",
          "stages": st, "unprofiled_map_cpu_ms": 27.5, "numpy_floor_ms": 7.5}
    _targets(fl, 1.45e6, 4.5e3, 2240.0, 40000)
    assert fl["reached_vs_control"] is False and fl["floor_reaches_vs_control"] is True
    b = fl["bound"]
    assert "1000x per-cell python-control (2.24e+03 cells/s) needs 2.24e+06 cells/s" in b
    assert "17.9 ms CPU for 40000 cells; missed (map 27.5 ms CPU" in b
    # required stages only (20.2 ms), the four largest named in order
    assert "required stages measure 20.2 ms ('first pass' 11.1, 'cluster polish' 2.7, " \
           "'shape polish' 2.3, 'shape starts' 2.1 ms), 2.3 ms over" in b
    assert "7.5 ms for their counted work" in b
    assert "batched eigvals" not in b  # reached (1.45e6 > 100 x 4.5e3): no clause
