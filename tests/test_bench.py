"""Smoke test of scripts/bench.py with tiny sizes.

Checks the JSON contract only (keys, finite positive figures, agreement of
the batched results with their per-point baselines); no timing assertion:
timings belong to the benchmark itself, measured side by side in one run.
"""

import contextlib
import io
import json
import math
import os

import pytest
from _programs import program

KEYS = (
    "gain_map_cells_per_s", "baseline_cells_per_s", "gain_map_speedup",
    "kd_interval_points_per_s", "kd_interval_baseline_points_per_s",
    "kd_interval_speedup", "sim_steps_per_s", "sim_baseline_steps_per_s",
    "sim_speedup", "peak_memory_mb", "eigvals_matrices_per_s",
    "gain_map_cpu_cells_per_s", "baseline_cpu_cells_per_s", "gain_map_cpu_speedup",
    "kd_interval_cpu_speedup", "robust_kd_s", "robust_kd_dense_s", "robust_kd_dense_ratio",
)


#: The smoke run's designs file for the gate's two timings (gate_paper_s
#: in the test process, cli_cold_s's check_margins.py in a new one): the
#: paper's path/human design of designs/paper.toml, the loop of issue 12's
#: figures.  paper.toml's rcm/perfect design (its delay margin walks 471
#: ticks of delay) is 0.54 of the file's 0.66 s a check, measured; the
#: bench's default stays paper.toml.
SMOKE_GATE = """[requirements]
min_gain_margin = 2.0
min_phase_margin_deg = 45.0
min_delay_margin_s = 0.05

[[design]]
name = "path, cooperative (paper k_d 0.08)"
task = "path"
user = "human"
k_d = 0.08
"""


@pytest.mark.slow  # a dozen fresh processes
def test_bench_json_smoke(monkeypatch, tmp_path):
    from bench import startup

    mod = program("bench.py")
    # the untimed warm-up main job (it fills the derivation cache before the
    # timed runs) recorded, not run: a gain_map.py job of 2.5 s of CPU (main
    # process and two workers) that no figure below reads.  The timed job and
    # every other program still run as fresh processes.
    warmups, timed = [], []
    run_timed = startup._run_timed
    monkeypatch.setattr(startup, "_run", lambda args, cache=None, shipped=True:
                        warmups.append((list(args), cache, shipped)) or 0.0)
    monkeypatch.setattr(startup, "_run_timed", lambda args, cache=None, shipped=True:
                        timed.append(list(args)) or run_timed(args, cache, shipped))
    # the paper maps run first on glibc's defaults, then bench_maps makes the
    # programs' heap setting: forget one an earlier test's run_main made in
    # this process (its glibc state stays; the JSON's contract is checked)
    from analysis import heap
    monkeypatch.setattr(heap, "_applied", None)
    gate_file = tmp_path / "smoke_gate.toml"
    gate_file.write_text(SMOKE_GATE)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = mod.main(["--json", "--map-n", "12", "--baseline-cells", "4",
                       "--kd-points", "6", "--kd-baseline-points", "1",
                       "--sim-batch", "3", "--sim-baseline", "1", "--sim-duration", "0.2",
                       "--memory-n", "16", "--repeat", "1", "--maps-repeat", "1",
                       "--sim-repeat", "1",
                       "--main-job-n", "4", "--startup-repeat", "1",
                       "--maps-n", "6", "--control-cells", "2", "--eig-cells", "10",
                       "--mc-samples", "20", "--human-memory-n", "5",
                       "--uncached-repeat", "0", "--robust-dense-n", "2",
                       "--validate-repeat", "0", "--gate-file", str(gate_file)])
    assert rc == 0
    out = json.loads(buf.getvalue())  # exactly one JSON object
    for key in KEYS:
        v = out[key]
        assert isinstance(v, float) and math.isfinite(v) and v > 0, (key, v)
    # the batched answers agree with the per-point python-control baselines
    assert out["gain_map_vs_baseline_max_abs_diff"] < 1e-9
    assert out["kd_interval_vs_baseline_max_abs_diff"] < 2e-9  # two 1e-9 tolerances
    assert out["gain_map_cells"] == 144 and out["memory_map_cells"] == 256
    assert out["blas_threads"] == int(os.environ["OPENBLAS_NUM_THREADS"])
    # fresh-process timings of the main job and the programs (warm cache;
    # the empty-cache runs, each a full derivation, left out here)
    assert isinstance(out["main_job_s"], float) and math.isfinite(out["main_job_s"])
    assert out["main_job_s"] > 0 and out["main_job_n"] == 4
    assert out["main_job_cpu_s"] > 0  # the job's processes, workers included
    assert set(out["cli_cold_s"]) == {"stable_kd.py", "margins.py", "check_margins.py"}
    assert all(isinstance(v, float) and math.isfinite(v) and v > 0
               for v in out["cli_cold_s"].values())
    assert out["main_job_uncached_s"] is None and out["cli_uncached_s"] is None
    # the warm-up is the timed job itself, in this environment's cache
    assert warmups == [(timed[0], None, True)] and timed[0][0] == "gain_map.py"
    assert timed[0][timed[0].index("--n") + 1] == "4"
    # --gate-file: both gate timings on the smoke's file
    assert out["gate_paper_designs"] == 1
    assert ["check_margins.py", str(gate_file)] in timed
    assert out["cli_derived_s"] is None and out["validate_s"] is None
    assert set(out["cli_cold_cpu_s"]) == set(out["cli_cold_s"])
    assert all(v is None or v > 0 for v in out["cli_cold_cpu_s"].values())
    # the robust set (Edge Theorem, certified) lies inside the dense grid's
    # necessary set; the box's worst operator is a vertex, a grid point
    assert out["robust_kd_certified"] is True and out["robust_kd_method"] == "edge theorem"
    assert out["robust_kd_dense_upper_diff"] < 1e-8
    # the lifted loop: certified by branch and bound, the grid's end at or
    # above it (necessary side)
    assert out["robust_kd_lifted_certified"] is True
    assert out["robust_kd_lifted_method"] == "branch and bound"
    assert out["robust_kd_lifted_dense_upper_excess"] >= -1e-9
    assert out["robust_kd_lifted_s"] > 0 and out["robust_kd_lifted_dense_ratio_est"] > 0
    # the filtered lifted box: the tick model's family, certified
    assert out["robust_kd_filter_certified"] is True
    assert out["robust_kd_filter_method"] == "branch and bound"
    assert 0.19 < out["robust_kd_filter_upper"] < out["robust_kd_lifted_upper"] + 0.01
    # the four paper maps: rates, ratios, and the same answers as eigvals
    assert [(m["task"], m["user"]) for m in out["maps"]] == [
        ("rcm", "perfect"), ("rcm", "human"), ("path", "perfect"), ("path", "human")]
    for m in out["maps"]:
        for key in ("cells_per_s", "cpu_cells_per_s", "speedup_vs_control",
                    "speedup_vs_eigvals", "limit_cells_per_s", "cpu_speedup_vs_control",
                    "cpu_speedup_vs_eigvals"):
            assert isinstance(m[key], float) and math.isfinite(m[key]) and m[key] > 0
        assert m["cells"] == 36 and m["stable_mismatches_vs_eigvals"] == 0
        assert m["max_abs_diff_vs_eigvals"] < 1e-9
        assert m["max_abs_diff_vs_control"] < 1e-9
        # what bounds the map (tests/test_bench_floor.py checks its content)
        fl = m["floor"]
        assert fl["numpy_floor_cells_per_s"] > 0 and isinstance(fl["bound"], str)
        for key in ("control", "eigvals"):  # issue 12's ratios as rates
            assert fl[f"needed_cells_per_s_vs_{key}"] > 0
            assert isinstance(fl[f"floor_reaches_vs_{key}"], bool)
        assert fl["stages"] and fl["numpy_floor_ms"] > 0
        # the same map first on glibc's default heap thresholds, bitwise equal
        d = m["library_default"]
        for key in ("cells_per_s", "speedup_vs_control", "speedup_vs_eigvals",
                    "cpu_speedup_vs_control"):
            assert isinstance(d[key], float) and math.isfinite(d[key]) and d[key] > 0
        assert d["identical_answers"] is True
        for x in (m, d):  # faults per map (getrusage): counts, not timings
            assert x["minor_faults_per_map"] >= 0 and x["control_cells_per_s_median"] > 0
    assert out["heap"]["switch"] == "VFSTAB_KEEP_HEAP=0 turns it off"
    assert out["heap"]["kept"] is (os.environ.get("VFSTAB_KEEP_HEAP") != "0"
                                   and os.confstr("CS_GNU_LIBC_VERSION").startswith("glibc"))
    assert "interleaved" in out["maps_timing"]
    # the cone's maps on the job's logit k_d axis
    assert [m["y_spacing"] for m in out["maps"]] == ["logit", "logit", "linear", "linear"]
    for key in ("monte_carlo_samples_per_s", "gate_paper_s", "human_map_peak_memory_mb",
                "human_map_peak_rss_mb"):
        assert isinstance(out[key], float) and out[key] > 0, key
    assert out["human_map_cells"] == 25  # measured in a fresh process
    assert out["human_map_peak_rss_mb"] >= out["human_map_rss_before_mb"] > 0
    assert "load average" in out["uptime"]


def test_gate_file_that_is_not_a_file_is_refused_naming_it(tmp_path, capsys):
    mod = program("bench.py")
    with pytest.raises(SystemExit) as exc:
        mod.main(["--gate-file", str(tmp_path / "none.toml")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"gate_file='{tmp_path / 'none.toml'}'" in err
    # a file that is no designs file: refused before any measurement (it
    # ended the run with a traceback after the maps, in check_margins.py)
    bad = tmp_path / "notes.toml"
    bad.write_text("these are notes, not designs\n")
    with pytest.raises(SystemExit) as exc:
        mod.main(["--gate-file", str(bad)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--gate-file: gate_file='{bad}'" in err


def test_startup_uncached_runs_get_new_empty_cache_folders(monkeypatch):
    # reference: the folders handed to the program runs (no process started)
    from bench import startup

    seen = []
    monkeypatch.setattr(startup, "_run_timed",
                        lambda args, cache=None, shipped=True: seen.append(cache) or (1.0, 0.5))
    assert startup._best(["stable_kd.py"], 3, uncached=True) == 1.0
    assert len(set(seen)) == 3 and all(c is not None and not os.path.exists(c) for c in seen)
    seen.clear()
    assert startup._best(["stable_kd.py"], 2, uncached=False) == 1.0
    assert seen == [None, None]  # this environment's cache


def test_startup_derived_runs_turn_the_shipped_code_off(monkeypatch):
    # reference: the environment handed to the program (no process started)
    from bench import startup

    envs = []

    class _Done:
        returncode = 0
        stderr = ""

    def fake(cmd, env, **kw):
        envs.append(env)
        return _Done()

    monkeypatch.setattr(startup.subprocess, "run", fake)
    monkeypatch.setenv("VFSTAB_SHIPPED", "0")  # the user's own setting is not inherited
    startup._best(["stable_kd.py"], 1, uncached=True)
    startup._best(["stable_kd.py"], 1, uncached=True, shipped=False)
    assert "VFSTAB_SHIPPED" not in envs[0] and envs[1]["VFSTAB_SHIPPED"] == "0"
    assert envs[0]["VFSTAB_CACHE_DIR"] != envs[1]["VFSTAB_CACHE_DIR"]


def test_validate_time_reports_wall_cpu_and_load(monkeypatch):
    from bench import startup

    calls = []
    monkeypatch.setattr(startup, "_run_timed",
                        lambda args, cache=None, shipped=True: calls.append(args) or (
                            [(3.0, 2.5), (2.0, 1.9)][len(calls) - 1]))
    got = startup.validate_time(2)
    assert got["validate_s"] == 2.0 and got["validate_cpu_s"] == 1.9  # the best run
    assert len(got["validate_load_average"]) == 2
    assert all(a[0] == "validate.py" and "--out" in a for a in calls)
