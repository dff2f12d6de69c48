"""The section criterion of analysis.periodicity (deviation from S-symmetry at
equal position along the path) on closed forms, its verdict's levels, a
short simulator run of case (e), and scripts/sine_periodicity.py --section."""

import csv
import io
import math
import os
import sys

import numpy as np
import pytest

from analysis.periodicity import (PeriodicityRun, periodicity_deviation, section_deviation,
                                  section_verdict)

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "scripts"))
import sine_periodicity as sp  # noqa: E402

LAM = 0.07


def _odd(s):
    """S-symmetric by construction: odd harmonics of the wavelength only
    (e(x + lambda/2) = -e(x)), one of them at the 33rd."""
    k = 2 * np.pi / LAM
    return np.sin(k * s) + 0.3 * np.sin(3 * k * s) + 0.01 * np.sin(33 * k * s)


def _positions(K=24000):
    """A quasi-periodic advance: irrational rotation, non-uniform speed."""
    j = np.arange(K)
    w = (math.sqrt(5) - 1) / 2 / 159.3
    return (j * w + 0.013 * np.sin(2 * np.pi * j * w)) * LAM


def test_section_deviation_closed_forms():
    """Symmetric: at the interpolation's floor; an even harmonic a cos(2 k x)
    added: sigma = RMS(2 a cos(2 k x)) / RMS(e) (closed form, the last half)
    to 1e-7 relative; a motion of a whole number of frames (318 a wavelength,
    the shifted point a sample): rounding; an odd count (317): the shifted
    point between samples, 1.8e-4 with the 33rd harmonic (9.6 samples a
    cycle), below the criterion's 1e-3."""
    x = _positions()
    assert section_deviation(_odd(x), x, LAM) < 1e-8
    a = 0.05 * np.cos(4 * np.pi * x / LAM)
    e = _odd(x) + a
    h = x.size // 2
    ref = np.sqrt(np.mean((2 * a[h:]) ** 2)) / np.sqrt(np.mean(e[h:] ** 2))
    assert section_deviation(e, x, LAM) == pytest.approx(ref, rel=1e-7)
    j = np.arange(24000)
    x2 = (j % 318) / 318 * LAM + (j // 318) * LAM
    assert section_deviation(_odd(x2), x2, LAM) < 1e-12
    x3 = (j % 317) / 317 * LAM + (j // 317) * LAM
    assert 1e-6 < section_deviation(_odd(x3), x3, LAM) < 1e-3
    # a run that is not a graph over x (two values at one position) is not
    # symmetric: a torus-like scatter of 10 % reads at that size
    rng = np.random.default_rng(0)
    noisy = _odd(x) + 0.1 * rng.standard_normal(x.size)
    assert section_deviation(noisy, x, LAM) > 0.1


def test_section_deviation_bad_input():
    x = _positions(100)
    assert section_deviation(np.full(100, np.nan), x, LAM) == math.inf
    assert math.isnan(section_deviation(np.ones(100), np.zeros(100), LAM))
    for args, name in (((np.ones(10), np.ones(10), LAM), "fewer than 16"),
                       ((np.ones(20), np.ones(21), LAM), "one shape"),
                       ((np.ones(20), np.ones(20), 0.0), "wavelength"),
                       ((np.ones(20), np.ones(20), math.nan), "wavelength")):
        with pytest.raises(ValueError, match=name):
            section_deviation(*args)


def _run(section, ratio=0.5, diverged=False):
    return PeriodicityRun(0.2, False, 150.0, 1.0, ratio, 0.0, 1000, diverged, ratio, section)


def test_section_verdict_levels():
    """Below: section < 1e-3 and not diverged; above: the deviation D >= 0.1
    of the error or diverged (transition_verdict's test); nan: undecided."""
    assert section_verdict(_run(5e-4, ratio=2e-2), _run(0.5, ratio=0.5))
    assert section_verdict(_run(5e-4), _run(math.inf, ratio=math.inf, diverged=True))
    assert not section_verdict(_run(2e-3), _run(0.5))                  # not symmetric below
    assert not section_verdict(_run(5e-4, diverged=True), _run(0.5))   # diverged below
    assert not section_verdict(_run(5e-4), _run(1e-5, ratio=0.05))     # not left above
    assert not section_verdict(_run(math.nan), _run(0.5))              # no reading below
    assert not section_verdict(_run(5e-4), _run(0.5, ratio=math.nan))  # no reading above
    # the script's verdict: the +1 primary-orbit check stands beside it
    assert sp._verdict(_run(5e-4), _run(0.5), None, None, section=True)
    assert not sp._verdict(_run(5e-4), _run(0.5), False, None, section=True)
    assert sp._verdict(_run(5e-4), _run(1e-5, ratio=1e-5), True, False, section=True)


def test_case_e_time_shift_floor_is_not_the_motion():
    """Case (e) (operator 0.15 s, 1000 N/m, one frame) at k_d 0.2083, 1 %
    below its Lyapunov reading 0.21040, 6000 frames of models.simulate from
    its start: the time-shift deviation D is above 1e-2 of the error (the
    floor that failed the transition reading there: 1.28e-2), the same run
    at equal position is S-symmetric below 1e-3 (the frame map is
    S-equivariant, so the symmetric motion exists; its top transverse
    Lyapunov exponent is -0.24 /s at 0.207 and -0.31 /s at 0.209)."""
    from models.simulate import simulate
    from models.tasks import SinePath
    from models.users import HumanModel

    case = sp._sine_cases()[131]
    assert case.user == "human" and "human_gain=1000" in case.label
    d = case.design()
    frames = 6000
    dt = d["sensor_period"]
    geom = SinePath()
    kw = {k: d[k] for k in ("c", "c_tau", "force", "servo_period", "servo_delay",
                            "sensor_period", "sensor_latency", "error_scale", "human_gain",
                            "human_delay")}
    r = simulate("path", "human", duration=frames * dt, progress=False, k_d=0.2083,
                 path=SinePath(end=geom.start + 2 * d["c"] * d["force"] * frames * dt + 0.1),
                 human=HumanModel(push_variation=0.0, tremor=0.0), **kw)
    e, x = r.errors, r.along
    ratio = periodicity_deviation(e, x, geom.wavelength, dt, with_ratio=True)[-1]
    sigma = section_deviation(e, x, geom.wavelength)
    assert ratio > 1e-2 and sigma < 1e-3


def test_section_fill_only_its_rows(tmp_path):
    """--section fills the section columns of the rows asked for and leaves
    every other cell as it was; a row without a reading gets blanks."""
    case = sp._sine_cases()[0]
    rows = [dict(task="path", user=case.user, label=case.label or "defaults",
                 kd_reading="0.1919", method=sp._METHOD_ORBIT, bifurcation="complex pair",
                 agrees="True"),
            dict(task="path", user=case.user, label=case.label or "defaults",
                 kd_reading="", method=sp._METHOD_ORBIT, agrees="False",
                 section_lo="0.5")]
    text = sp._table_text(rows)

    class A:
        rel, max_frames, workers = 0.005, 600, 1

    out, summary = sp._section_fill(text, A, {1, 2})
    got = list(csv.DictReader(io.StringIO(out)))
    assert list(got[0]) == list(sp._COLUMNS)
    assert got[0]["frames_section"] == "600" and got[0]["agrees_section"] in ("True", "False")
    assert float(got[0]["section_lo"]) >= 0 and got[0]["agrees"] == "True"
    assert got[1]["section_lo"] == "" and got[1]["agrees"] == "False"
    assert summary["n_section"] == 1
    # rows not asked for keep their cells
    out2, _ = sp._section_fill(text, A, {1})
    assert list(csv.DictReader(io.StringIO(out2)))[1]["section_lo"] == "0.5"


def test_section_cli_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    for argv, name in ((["--section", str(tmp_path / "none.csv")], "--section"),
                       (["--section", str(bad)], "--section"),
                       (["--section", str(bad), "--no-section"], "--no-section"),
                       (["--section", str(bad), "--cases", "full"], "--section")):
        with pytest.raises(SystemExit) as ex:
            sp.main(argv + ["--out", str(tmp_path / "o")])
        assert ex.value.code == 2, argv
        assert name in capsys.readouterr().err
    good = tmp_path / "good.csv"
    good.write_text(sp._table_text([dict(task="path", user="perfect", label="defaults",
                                 kd_reading="0.19", method=sp._METHOD_ORBIT)]))
    with pytest.raises(SystemExit) as ex:
        sp.main(["--section", str(good), "--rows", "2", "--out", str(tmp_path / "o")])
    assert ex.value.code == 2 and "--rows" in capsys.readouterr().err
