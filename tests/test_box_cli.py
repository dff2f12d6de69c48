"""Operator boxes (LO:HI) on scripts/margins.py and scripts/root_locus.py.

References: the library's robust results (analysis.robust, tested against
point sets and eigenvalues in tests/test_robust.py) for the CLI's numbers,
and each operator's own exact point D-decomposition for the root loci (the
robust upper end is the first crossing of the operator that sets it, and no
vertex crosses below it).
"""

import json

import pytest
from _programs import program, run_program

from analysis import margins, stable_kd_intervals

#: Tick-rate path loop (Edge Theorem), a 2-tick human delay (a few states: quick).
TICK = dict(sensor_period=1 / 300, sensor_latency=1 / 300, human_delay=2 / 300)
TICK_ARGS = ["--sensor-period", repr(1 / 300), "--sensor-latency", repr(1 / 300),
             "--human-delay", repr(2 / 300)]


def test_margins_cli_box_json_is_the_library_result(capsys):
    args = ["--task", "path", "--user", "human", "--k-d", "0.3", *TICK_ARGS,
            "--arm-mass", "0.5:1.0", "--arm-damping", "2:50", "--json"]
    assert program("margins.py").main(args) == 0
    out = json.loads(capsys.readouterr().out)
    lib = margins("path", "human", k_d=0.3, arm_mass=(0.5, 1.0), arm_damping=(2.0, 50.0),
                  **TICK)
    assert out["verdict"] == "stable" and out["certified"] is True
    assert out["gain_margin"] == pytest.approx(lib.gain_margin, rel=1e-12)
    assert out["gain_margin_operator"] == lib.gain_margin_operator
    assert out["phase_margin_deg"] == pytest.approx(lib.phase_margin_deg, rel=1e-12)
    assert out["box"] == {"arm_mass": [0.5, 1.0], "arm_damping": [2.0, 50.0]}
    assert out["parameters"]["arm_mass"] == [0.5, 1.0]
    assert "not proved" not in out["note"].lower()   # phase, delay and disk: certified
    assert out["phase_margin_bounds"] == pytest.approx(list(lib.phase_margin_bounds))
    assert out["disk_margin_bounds"] == pytest.approx(list(lib.disk_margin_bounds))
    assert out["proved"] == lib.proved


def test_margins_cli_box_printout_says_what_is_certified_and_sampled(capsys):
    args = ["--task", "path", "--user", "human", "--k-d", "0.3", *TICK_ARGS,
            "--arm-mass", "0.5:1.0"]
    assert program("margins.py").main(args) == 0
    text = capsys.readouterr().out
    assert text.startswith("stable: path/human, k_d = 0.3, operator box arm_mass 0.5:1")
    assert "worst over the box (certified), set by arm_mass=" in text
    assert text.count("NOT proved") == 0
    assert text.count("worst over the box, certified: in [") == 3   # phase, delay, disk


def test_margins_cli_lifted_box_is_not_verified(capsys, monkeypatch):
    # a loop without a checked polynomial family (made so here: every loop
    # of the model has one, analysis.robust_ctrl): the robust set is of
    # sampled operators
    from analysis import robust_bnb

    def no_family(*a, **k):
        raise robust_bnb.NoFamily("no family (test)")

    monkeypatch.setattr(robust_bnb, "lifted_method", no_family)
    args = ["--task", "path", "--user", "human", "--arm-mass", "0.5:1.0",
            "--force-filter-hz", "10", "--require-stable"]
    assert program("margins.py").main(args) == 1
    cap = capsys.readouterr()
    assert cap.out.startswith("NOT VERIFIED") and "NOT certified" in cap.out
    assert "NOT VERIFIED" in cap.err


@pytest.mark.parametrize("extra, words", [
    (["--arm-mass", "3:1"], ["--arm-mass", "0 <= lo <= hi"]),
    (["--arm-mass", "1:x"], ["--arm-mass", "LO:HI"]),
    (["--arm-stiffness", "-1:5"], ["--arm-stiffness", "0 <= lo <= hi"]),
    (["--arm-mass", "0.5:1", "--control"], ["--control", "--arm-mass"]),
])
def test_margins_and_root_locus_cli_bad_box_exit_2_naming_it(capsys, tmp_path, extra, words):
    for name, more in (("margins", []), ("root_locus", ["--out", str(tmp_path / "r.png")])):
        if "--control" in extra and name == "root_locus":
            continue
        with pytest.raises(SystemExit) as exc:
            program(f"{name}.py").main(["--task", "path", "--user", "human", *extra, *more])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert all(w in err for w in words), err


def test_box_root_locus_family_against_point_sets():
    from analysis.rootlocus import box_root_locus

    box = dict(arm_mass=(0.5, 1.0), arm_stiffness=(100.0, 1000.0))
    res = box_root_locus("path", "human", n=60, arm_damping=6.45, **TICK, **box)
    s = res.stable_set
    assert res.certified and s.certified and len(s.intervals) == 1
    hi = s.intervals[0][1]
    roles = [r for r, _, _ in res.loci]
    assert roles.count("vertex") == 3 and roles[-1].startswith("sets k_d = ")
    for role, op, rl in res.loci:
        # each locus' crossings are its own exact point set's ends
        point = stable_kd_intervals("path", "human", arm_damping=6.45, **TICK, **op)
        assert [k for k, _ in rl.crossings] == pytest.approx(
            [c.value for c in point.crossings], abs=1e-9)
        assert min(k for k, _ in rl.crossings) >= hi - 1e-8
    worst_first = min(k for k, _ in res.loci[-1][2].crossings)
    assert worst_first == pytest.approx(hi, abs=1e-8)
    json.dumps(res.to_dict())


def test_box_root_locus_refuses_a_point_and_a_box_too_large():
    from analysis.rootlocus import MAX_BOX_LOCI, box_root_locus

    with pytest.raises(ValueError, match="needs a range"):
        box_root_locus("path", "human", arm_mass=(0.5, 0.5))
    big = dict(arm_mass=(0.5, 1.0), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0),
               human_gain=(100.0, 500.0), human_delay=(0.01, 0.02))
    with pytest.raises(ValueError, match=f"at most {MAX_BOX_LOCI} loci"):
        box_root_locus("path", "human", **big)


@pytest.mark.slow
def test_root_locus_cli_box(tmp_path):
    # in this process (tests/_programs.py; tests/test_analysis_cli.py's
    # test_root_locus_png_subprocess starts the program in a new interpreter)
    out = tmp_path / "rl.png"
    r = run_program("root_locus.py", "--task", "path", "--user", "human", *TICK_ARGS,
                    "--arm-mass", "0.5:1.0", "--n", "60", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    assert js["certified"] is True and js["stable_set"]["certified"] is True
    assert len(js["loci"]) == 2 and out.stat().st_size > 10_000
    hi = js["stable_set"]["intervals"][0][1]
    worst = [lc for lc in js["loci"] if lc["role"].startswith("sets")]
    assert worst and min(c[0] for c in worst[0]["crossings"]) == pytest.approx(hi, abs=1e-8)
