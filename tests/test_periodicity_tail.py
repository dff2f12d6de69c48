"""The tail criterion of analysis.periodicity (one state per run from the
deviation from S-symmetry at equal position and its trend over the last
half) on closed forms, its verdict with the +1 primary-orbit check, the
Lyapunov reading's horizon rule (analysis.orbit_lyapunov.lyapunov_boundary's
``extend``) on a stub, and scripts/sine_periodicity.py --tail."""

import csv
import io
import json
import math
import os
import sys

import numpy as np
import pytest

from analysis.periodicity import PeriodicityRun, section_tail, tail_state, tail_verdict

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "scripts"))
import sine_periodicity as sp  # noqa: E402

LAM, DT, P = 0.07, 1 / 30, 150.0


def _record(rate, a0=1e-2, K=9600):
    """An S-symmetric motion (odd harmonics of the wavelength) plus a
    symmetry-breaking even harmonic ``a0 e^{rate t} cos(2 k x)``: ``E(x +
    lambda/2) + e(x) = 2 a0 e^{rate t} cos(2 k x)``, so the windows' sigma is
    ``sqrt(2) a0 e^{rate t_w} / RMS e`` and the slope of ``ln sigma_w`` is
    ``rate`` (to the order ``a0^2`` of the error's own RMS)."""
    j = np.arange(K)
    x = j * (LAM / 2) / P + 0.3 * LAM           # half a wavelength in P frames
    k = 2 * np.pi / LAM
    t = j * DT
    e = np.sin(k * x) + 0.2 * np.sin(3 * k * x) + a0 * np.exp(rate * t) * np.cos(2 * k * x)
    return e, x


@pytest.mark.parametrize("rate", [-0.01, 0.0, 0.01])
def test_section_tail_rate_is_the_closed_form(rate):
    e, x = _record(rate, a0=1e-3)
    r, se, rq, seq, n, span = section_tail(e, x, LAM, DT, P)
    assert span == pytest.approx(4800 * DT) and n == 16                             # 4800 frames / 300 a wavelength
    assert r == pytest.approx(rate, abs=2e-5) and rq == pytest.approx(rate, abs=2e-5)
    assert se < 1e-5 and seq < 1e-5


def _run(section, tail=(math.nan,) * 4 + (0, 160.0), ratio=0.01, diverged=False, P=150.0):
    return PeriodicityRun(0.2, False, P, 1.0, ratio, 0.0, 9600, diverged, ratio, section,
                          tail)


def test_tail_state_on_decaying_and_flat_synthetic_runs():
    """The states of the rule (analysis.periodicity docstring) on the closed
    forms above: a decaying symmetry-breaking part at sigma >= 1e-3 is
    converging, the same part flat is left (evidence of leaving, not merely
    not converged), growing below 1e-3 is undecided."""
    for rate, a0, want in ((-0.01, 1e-2, "converging"), (0.0, 1e-2, "left"),
                           (0.01, 1e-6, "undecided"), (0.0, 1e-6, "on"),
                           (-0.01, 1e-6, "on")):
        e, x = _record(rate, a0)
        sig = math.sqrt(2) * a0 * np.exp(rate * 0.75 * 9600 * DT)
        run = _run(sig, section_tail(e, x, LAM, DT, P))
        assert (run.section >= 1e-3) == (a0 == 1e-2)
        assert tail_state(run) == want, (rate, a0)
    # decaying from far away (D >= 0.1): undecided; diverged: left; no trend: undecided
    dec = (-0.01, 1e-4, -0.01, 1e-4, 16, 160.0)
    assert tail_state(_run(0.5, dec, ratio=0.2)) == "undecided"
    assert tail_state(_run(math.inf, diverged=True)) == "left"
    assert tail_state(_run(0.5)) == "undecided"
    assert tail_state(_run(math.nan, dec)) == "undecided"
    # beyond three standard errors, over the half and its second half
    assert tail_state(_run(0.5, (-0.01, 0.004, -0.01, 1e-4, 16, 160.0))) == "left"
    assert tail_state(_run(0.5, (-0.01, 1e-4, 0.001, 1e-4, 16, 160.0))) == "left"
    # a fall of ln sigma under 0.1 over the span: flat, not decaying
    assert tail_state(_run(0.5, (-1e-4, 1e-6, -1e-4, 1e-6, 16, 160.0))) == "left"


def test_tail_verdict_and_the_plus_one_check():
    on = _run(1e-6, (0.0, 1e-3, 0.0, 1e-3, 16, 160.0))
    conv = _run(0.01, (-0.01, 1e-4, -0.01, 1e-4, 16, 160.0))
    left = _run(0.2, (0.0, 1e-3, 0.0, 1e-3, 16, 160.0), ratio=0.05)
    und = _run(0.01, (-0.01, 1e-4, -0.01, 1e-4, 16, 160.0), ratio=0.3)
    assert tail_verdict(on, left) and tail_verdict(conv, left)
    assert not tail_verdict(on, conv)                 # still converging above
    assert not tail_verdict(on, on) and not tail_verdict(und, left)
    assert not tail_verdict(left, left)
    # +1 crossing: a settled upper run off the primary has left it; a lower
    # run off the primary does not count
    assert tail_verdict(on, on, True, False) and tail_verdict(on, conv, None, False)
    assert not tail_verdict(on, on, True, True) and not tail_verdict(on, left, False, None)
    assert not tail_verdict(on, und, True, False)


def test_primary_half_period_extrapolated_on_a_line():
    """Where the primary orbit is not continued past the crossing (nan), the
    line through its half periods at the two lower runs: exact on a line."""
    kds = [0.995, 1.005, 0.99, 1.01]
    line = [150 + 40 * (k - 1) for k in kds]
    hi, hi2 = sp._extrapolated_primary([line[0], math.nan, line[2], math.nan], kds)
    assert hi == pytest.approx(line[1], rel=1e-14) and hi2 == pytest.approx(line[3], rel=1e-14)
    # the orbit's own value wins where it exists
    assert sp._extrapolated_primary([line[0], 7.0, line[2], 8.0], kds) == [7.0, 8.0]
    assert all(math.isnan(v) for v in sp._extrapolated_primary([math.nan] * 4, kds))
    # row 26's numbers: 155.32 frames against 153.95 + slope -> off by 6e-3 > 5e-4
    run = _run(1e-9, P=155.32)
    assert sp._on_primary(run, 154.40) is False and sp._on_primary(_run(1e-9, P=154.41),
                                                                    154.40) is True


def test_section_tail_bad_input():
    e, x = _record(0.0)
    for args, name in (((e[:10], x[:10], LAM, DT, P), "fewer than 16"),
                       ((e, x[:-1], LAM, DT, P), "one shape"),
                       ((e, x, -1.0, DT, P), "wavelength"),
                       ((e, x, LAM, 0.0, P), "dt"),
                       ((e, x, LAM, DT, -3.0), "half_period")):
        with pytest.raises(ValueError, match=name):
            section_tail(*args)
    assert math.isnan(section_tail(e, x, LAM, DT, math.nan)[0])
    assert section_tail(e[:3000], x[:3000], LAM, DT, P)[4] == 5       # under 8: no trend
    assert math.isnan(section_tail(e[:3000], x[:3000], LAM, DT, P)[0])
    bad = e.copy()
    bad[-1] = np.nan
    assert math.isnan(section_tail(bad, x, LAM, DT, P)[0])


def test_lyapunov_horizon_rule_on_a_stub(monkeypatch):
    """lyapunov_boundary's ``extend``: an undecided evaluation (on the
    motion, |exponent| <= error) is repeated at the next horizon; the stub's
    exponent is 10 (k - 0.2) 1/s with an error 0.05 / (frames / 12000): at
    12 000 frames undecided within 5e-3 of 0.2, at 48 000 within 1.25e-3."""
    import analysis.orbit_lyapunov as ol

    calls = []

    def stub(kd, user="perfect", *, frames=24000, **kw):
        calls.append(frames)
        ex, err = 10 * (kd - 0.2), 0.05 * 12000 / frames
        return ol.TransverseLyapunov(k_d=kd, exponent=ex, error=err, halves=(ex, ex),
                                     spectrum=np.array([ex]), ratio=0.01, frames=frames)

    monkeypatch.setattr(ol, "transverse_lyapunov", stub)
    short = ol.lyapunov_boundary(0.18, xtol=1e-4)
    assert set(calls) == {12000}
    assert short.bracket[1] == pytest.approx(0.195, abs=2e-5)          # exponent + error = 0
    calls.clear()
    long = ol.lyapunov_boundary(0.18, xtol=1e-4, extend=(24000, 48000))
    assert {24000, 48000} <= set(calls)
    assert long.bracket[1] == pytest.approx(0.19875, abs=2e-5)
    assert "repeated at 24000, 48000" in long.note and not long.proved
    with pytest.raises(ValueError, match="extend"):
        ol.lyapunov_boundary(0.18, extend=(12000,))


def test_tail_cli_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    for argv, name in ((["--tail", str(tmp_path / "none.csv")], "--tail"),
                       (["--tail", str(bad)], "--tail"),
                       (["--tail", str(bad), "--no-tail"], "--no-tail"),
                       (["--tail", str(bad), "--section", str(bad)], "--section"),
                       (["--tail", str(bad), "--cache", "x"], "--tail")):
        with pytest.raises(SystemExit) as ex:
            sp.main(argv + ["--out", str(tmp_path / "o")])
        assert ex.value.code == 2, argv
        assert name in capsys.readouterr().err
    good = tmp_path / "good.csv"
    good.write_text(sp._table_text([dict(task="path", user="perfect", label="defaults",
                                 kd_reading="0.19", method=sp._METHOD_ORBIT,
                                 kd_floquet_constant_push="0.19")]))
    with pytest.raises(SystemExit) as ex:
        sp.main(["--tail", str(good), "--rows", "2", "--out", str(tmp_path / "o")])
    assert ex.value.code == 2 and "--rows" in capsys.readouterr().err


def test_tail_fill_only_its_rows():
    """--tail fills the tail columns of the rows asked for (a short run of
    the paper's default design, no Lyapunov row) and leaves every other cell."""
    case = sp._sine_cases()[0]
    rows = [dict(task="path", user=case.user, label=case.label or "defaults",
                 kd_reading="0.4015", method=sp._METHOD_ORBIT, bifurcation="complex pair",
                 kd_floquet_constant_push="0.4015", agrees="True", section_lo="0.25"),
            dict(task="path", user=case.user, label=case.label or "defaults",
                 kd_reading="", method=sp._METHOD_ORBIT, agrees="False",
                 agrees_tail="x")]
    text = sp._table_text(rows)

    class A:
        rel, max_frames, workers, lyapunov_cache = 0.005, 600, 1, None

    out, summary = sp._tail_fill(text, A, {1})
    got = list(csv.DictReader(io.StringIO(out)))
    assert list(got[0]) == list(sp._COLUMNS)
    assert got[0]["tail_state_lo"] in ("on", "converging", "left", "undecided")
    assert got[0]["agrees_tail_2rel"] in ("True", "False")
    assert got[0]["kd_reading_long"] == "0.4015" and got[0]["kd_lyapunov_long"] == ""
    assert got[0]["section_lo"] == "0.25" and got[0]["agrees"] == "True"   # old cells kept
    assert got[1]["agrees_tail"] == "x"                                    # not asked for
    assert summary["n_tail"] == 1 and summary["section_cells_differing"] == 1


@pytest.mark.parametrize("option, fill, counts", [
    ("--tail", "_tail_fill", dict(n_agree_tail_2rel=1, n_tail=1, n_agree_tail=1,
                                  n_agree_tail_long_2rel=1, n_agree_tail_long=1,
                                  section_cells_differing=0, disagree_tail_long_2rel=[])),
    ("--section", "_section_fill", dict(n_agree_section_2rel=1, n_section=1,
                                        n_agree_section=1, disagree_section_2rel=[])),
])
def test_fill_options_write_the_filled_table(tmp_path, capsys, monkeypatch, option, fill,
                                             counts):
    """--tail / --section read the table, pass the rows of --rows to their
    fill, write its text to --out and report the summary (the fill stubbed:
    its own tests are above and in test_periodicity_section.py)."""
    good = tmp_path / "good.csv"
    text = sp._table_text([dict(task="path", user="perfect", label="defaults", kd_reading="0.19",
                        method=sp._METHOD_ORBIT, bifurcation="complex pair",
                        kd_floquet_constant_push="0.19")] * 2)
    good.write_text(text)
    seen = {}

    def stub(t, args, only):
        seen.update(text=t, only=only)
        return t.replace("0.19", "0.20"), dict(counts)

    monkeypatch.setattr(sp, fill, stub)
    assert sp.main([option, str(good), "--rows", "2", "--out", str(tmp_path / "o"),
                    "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert seen == dict(text=text, only={2})
    written = (tmp_path / "o" / "sine_periodicity.csv").read_text()
    assert written == text.replace("0.19", "0.20") and summary["csv"].endswith(
        "sine_periodicity.csv")
    assert summary["rel"] == 0.005 and summary["runtime_s"] >= 0


def test_primary_at_runs_asks_only_plus_one_orbit_rows(monkeypatch):
    """The primary orbit's half periods are asked for the rows on an orbit
    reading at a +1 crossing with both brackets run, at their four k_d."""
    class R:
        def __init__(self, kd):
            self.k_d = kd

    case = sp._sine_cases()[0]
    todo = [(0, case, 0.1), (1, case, 0.2), (2, case, 0.3), (3, case, 0.4)]
    table = [dict(method=sp._METHOD_ORBIT, bifurcation="+1 (fold)"),
             dict(method=sp._METHOD_ORBIT, bifurcation="complex pair"),
             dict(method="transverse Lyapunov ...", bifurcation="+1"),
             dict(method=sp._METHOD_ORBIT, bifurcation="+1")]
    one = [(R(0.099), R(0.101)), (R(0.198), R(0.202)), (R(0.297), R(0.303)), None]
    two = [(R(0.098), R(0.102)), (R(0.196), R(0.204)), (R(0.294), R(0.306)), None]
    asked = []
    monkeypatch.setattr(sp, "_primary_job", lambda job: asked.append(job) or [7.0] * 4)
    primary, kds = sp._primary_at_runs(todo, table, one, two, workers=1)
    assert primary == {0: [7.0] * 4} and kds == {0: [0.099, 0.101, 0.098, 0.102]}
    assert [j[2] for j in asked] == [[0.099, 0.101, 0.098, 0.102]]
    assert asked[0][0] == case.user


def test_cache_options_refuse_unusable_paths_before_any_run(tmp_path, capsys):
    """--cache and --lyapunov-cache: an empty value, a folder, a file in a
    folder that does not exist are refused (exit 2, naming the option) before
    any run (an empty --cache used to run without a cache, a folder gave a
    traceback, a missing folder failed at the end when the readings were
    written); --lyapunov-cache is refused without --tail."""
    table = tmp_path / "t.csv"
    table.write_text(sp._table_text([]))
    cases = (
        (["--cases", "full", "--cache", ""], "--cache: '' is empty"),
        (["--cases", "full", "--cache", str(tmp_path)], "--cache: .* is a folder"),
        (["--cases", "full", "--cache", str(tmp_path / "no" / "c.jsonl")],
         "--cache: .* does not exist"),
        (["--tail", str(table), "--lyapunov-cache", ""], "--lyapunov-cache: '' is empty"),
        (["--tail", str(table), "--lyapunov-cache", str(tmp_path / "no" / "c.jsonl")],
         "--lyapunov-cache: .* does not exist"),
        (["--lyapunov-cache", str(tmp_path / "c.jsonl")], "--lyapunov-cache is read only"),
    )
    import re

    for argv, message in cases:
        with pytest.raises(SystemExit) as ex:
            sp.main(argv + ["--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert ex.value.code == 2 and re.search(message, err), (argv, err)
    assert not (tmp_path / "o").exists()
