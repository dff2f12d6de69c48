"""The transverse Lyapunov exponent along the frame map's trajectory
(analysis.orbit_lyapunov).

References: the circle's one-frame orbit, whose monodromy in the frame that
turns with the tool is a constant matrix (the exponents are ln|eig| / (N T)
of it: eigenvalues against QR along a trajectory); the sine's periodic orbit
on the curve scaled by its r (the exponent is the Floquet reading ln rho /
period of analysis.orbit_floquet); closed forms for the derivative filter
and the tangent; stub exponent curves for the zero-crossing search.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

import analysis.orbit_floquet as of
from analysis import orbit_lyapunov as ol


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield


@pytest.fixture(scope="module")
def circle():
    """The 20 mm circle at k_d 0.15 (paper design): the orbit and the
    trajectory's exponents (3000 frames, 0.3 s)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        g = of.CircleGeometry(0.02)
        o = of.orbit_floquet(g, 0.15, "perfect")
        r = ol.transverse_lyapunov(0.15, "perfect", geom=g, frames=3000, k=3)
    return o, r


def test_circle_exponents_are_the_constant_loop_eigenvalues(circle):
    """On the circle the trajectory converges to the relative equilibrium,
    where DG is Rot (Rot^-1 DG) with the bracket constant: the exponents are
    ln|eig| / (N T) of the one-frame monodromy.  Its leading transverse pair
    (-3.966 /s) and the next (-70.33 /s) to 1e-4 relative; the neutral one
    (the rotation, multiplier exactly 1) at index 1, 0 to 1e-10 /s."""
    o, r = circle
    dt = 10 / 300
    ref = np.log(np.abs(o.multipliers[:3])) / dt
    assert r.neutral_index == 1 and abs(r.neutral) < 1e-10
    assert r.neutral_offsets[0] < 1e-6
    assert abs(r.exponent / ref[0] - 1) < 1e-4
    assert np.allclose(r.transverse, ref[:2], rtol=1e-4)
    assert r.verdict == "transversely stable (estimate)"
    assert r.error < 1e-3 * abs(r.exponent)


def test_sine_orbit_exponent_is_its_floquet_exponent():
    """The paper design at k_d 0.17: on the curve scaled by the orbit's r,
    from the orbit's state, the top transverse exponent equals the orbit's
    Floquet exponent ln rho / (M N T) (-1.994 /s, a complex pair) to 1e-3
    relative, and the neutral one (the shift along the path) is 0 to 1e-3
    /s at index 1."""
    o = of.orbit_floquet(of.SineGeometry(), 0.17, "perfect")
    r = ol.transverse_lyapunov(0.17, "perfect", q=o.q, x0=o.state, frames=3000)
    assert o.frames == 303
    assert abs(r.exponent / o.exponent - 1) < 1e-3
    assert r.neutral_index == 1 and abs(r.neutral) < 1e-3
    assert r.ratio < 1e-6


def test_not_proved_in_object_json_and_printout(circle):
    _o, r = circle
    assert r.proved is False
    assert "NOT PROVED" in r.note and "NOT PROVED" in str(r)
    d = json.loads(r.to_json())
    assert d["proved"] is False and "NOT PROVED" in d["note"]
    assert d["exponent"] == pytest.approx(r.exponent)


@pytest.mark.parametrize("f", [0.003, 0.05, 1 / 4.2, 0.45])
def test_derivative_filter_on_complex_exponentials(f):
    """sum_m h_m x_{j-m} = i kappa x_j for x_j = exp(i kappa j): closed form."""
    m, h = ol._derivative_filter()
    kappa = 2 * math.pi * f
    resp = np.sum(h * np.exp(-1j * kappa * m))
    assert abs(resp / (1j * kappa) - 1) < 1e-11


def test_tangent_of_a_ramp_plus_sines():
    """Rows 3 + 0.4 j + sin(0.3 j) and cos(1.1 j): the tangent is the closed
    form derivative (the linear trend removed and added back)."""
    j = np.arange(600, dtype=float)
    S = np.vstack([3 + 0.4 * j + np.sin(0.3 * j), np.cos(1.1 * j)]).T
    V = ol._tangents(S)
    ref = np.vstack([0.4 + 0.3 * np.cos(0.3 * j), -1.1 * np.sin(1.1 * j)]).T
    half = ol._FD_HALF
    assert np.max(np.abs(V[half:-half] - ref[half:-half])) < 1e-9


def test_bad_input():
    with pytest.raises(ValueError, match="k_d"):
        ol.transverse_lyapunov(1.2)
    with pytest.raises(ValueError, match="frames"):
        ol.transverse_lyapunov(0.1, frames=100)
    with pytest.raises(ValueError, match="settle"):
        ol.transverse_lyapunov(0.1, frames=1000, settle=990)
    with pytest.raises(ValueError, match="k=9"):
        ol.transverse_lyapunov(0.1, frames=1000, k=9)
    with pytest.raises(ValueError, match="x0"):
        ol.transverse_lyapunov(0.1, frames=1000, x0=np.zeros(3))
    with pytest.raises(ValueError, match="step"):
        ol.lyapunov_boundary(0.1, step=0.5)
    with pytest.raises(ValueError, match="xtol"):
        ol.lyapunov_boundary(0.1, xtol=0.0)
    with pytest.raises(ValueError, match="start_kd"):
        ol.lyapunov_boundary(1.0)
    with pytest.raises(TypeError):
        ol.transverse_lyapunov(0.1, frames=1000, not_a_key=1.0)


def _stub(monkeypatch, lam, ratio=lambda k: 1e-3, err=1e-3):
    calls = []

    def fake(kd, user="perfect", **kw):
        calls.append(kd)
        return ol.TransverseLyapunov(k_d=kd, exponent=lam(kd), error=err,
                                     halves=(lam(kd), lam(kd)), spectrum=np.array([0.0]),
                                     ratio=ratio(kd))
    monkeypatch.setattr(ol, "transverse_lyapunov", fake)
    return calls


def test_boundary_finds_a_linear_zero(monkeypatch):
    """lambda = 20 (k_d - 0.2) /s, error 1e-3: the bisection's bracket sits
    error / slope = 5e-5 below the zero, the line through the stable
    evaluations finds the zero itself (slope 20), and kd_error covers the
    distance."""
    _stub(monkeypatch, lambda k: 20.0 * (k - 0.2))
    b = ol.lyapunov_boundary(0.18, xtol=1e-4)
    assert b.ended_by == "exponent"
    assert b.bracket[0] < b.kd_star <= b.bracket[1]
    assert abs(b.bracket[0] - 0.19995) < 3e-5
    assert b.slope == pytest.approx(20.0, rel=1e-9)
    assert abs(b.kd_star - 0.2) <= b.kd_error < 2e-4
    assert "reaches 0 at 0.2;" in b.note
    assert b.bracket[1] / b.bracket[0] - 1 <= 1e-4
    assert b.proved is False and "NOT PROVED" in str(b)
    assert json.loads(b.to_json())["proved"] is False


def test_boundary_says_when_the_trajectory_leaves_first(monkeypatch):
    """The trajectory leaves the symmetric motion at 0.19 (ratio 0.5) while
    the exponent is still -0.2 /s: the end is the departure, said so."""
    _stub(monkeypatch, lambda k: 20.0 * (k - 0.2), ratio=lambda k: 0.5 if k > 0.19 else 1e-3)
    b = ol.lyapunov_boundary(0.18, xtol=1e-4)
    assert b.ended_by == "left the motion"
    assert b.bracket[0] <= 0.19 <= b.bracket[1]
    assert "left the S-symmetric motion" in b.note
    # the line's zero (0.2) is 5 % past the departure: kd_error says so
    assert b.kd_error > 0.2 - b.bracket[1]


def test_boundary_steps_down_to_a_stable_start(monkeypatch):
    calls = _stub(monkeypatch, lambda k: 20.0 * (k - 0.2))
    b = ol.lyapunov_boundary(0.23, step=0.05, xtol=1e-3)
    assert calls[0] == 0.23 and abs(b.kd_star - 0.2) <= b.kd_error


def test_boundary_raises_without_a_stable_estimate(monkeypatch):
    _stub(monkeypatch, lambda k: 1.0)
    with pytest.raises(ArithmeticError, match="no transversely stable"):
        ol.lyapunov_boundary(0.2, max_steps=3)


def _script():
    import os
    import sys

    sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "scripts"))
    import sine_periodicity as sp

    return sp


def test_rows_option_parses_lists_and_ranges():
    sp = _script()
    assert sp._parse_rows("18,27, 67-70") == {18, 27, 67, 68, 69, 70}
    for bad in ("0", "5-3", "x", "3-", ""):
        with pytest.raises(ValueError):
            sp._parse_rows(bad)
    assert sp._parse_rows("150-156", last=156) == set(range(150, 157))
    with pytest.raises(ValueError, match="156 sine cases"):
        sp._parse_rows("150-157", last=156)


def test_update_replaces_rows_by_user_and_label(tmp_path):
    """Old rows kept (method and reading filled from the orbit reading), the
    new row of the same user and label in its place, column order the
    script's."""
    import csv
    import io

    sp = _script()
    old = tmp_path / "old.csv"
    with open(old, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["task", "user", "label", "kd_floquet_constant_push",
                                           "agrees_2rel", "agrees_transition_2rel"])
        w.writeheader()
        for lab, kd in (("a", "0.1"), ("b", "0.2")):
            w.writerow(dict(task="path", user="perfect", label=lab,
                            kd_floquet_constant_push=kd, agrees_2rel="True",
                            agrees_transition_2rel="True"))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=sp._COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerow({c: "" for c in sp._COLUMNS} | dict(task="path", user="perfect", label="b",
                                                    method="new", kd_reading="0.25"))
    out = list(csv.DictReader(io.StringIO(sp._merge(str(old), buf.getvalue()))))
    assert [r["label"] for r in out] == ["a", "b"]
    assert out[0]["method"] == sp._METHOD_ORBIT and out[0]["kd_reading"] == "0.1"
    assert out[0]["agrees_reading_2rel"] == "True"
    assert out[1]["method"] == "new" and out[1]["kd_reading"] == "0.25"
    assert list(out[0]) == list(sp._COLUMNS)


def test_cli_rejects_bad_rows_and_update(tmp_path, capsys):
    sp = _script()
    with pytest.raises(SystemExit) as e:
        sp.main(["--cases", "csv", "--rows", "3", "--out", str(tmp_path)])
    assert e.value.code == 2 and "--rows needs --cases full" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        sp.main(["--cases", "full", "--rows", "9-2", "--out", str(tmp_path)])
    assert e.value.code == 2 and "--rows" in capsys.readouterr().err
    # an empty list and a row past the grid's 156 sine cases (validation_cases)
    for bad in ("", "157"):
        with pytest.raises(SystemExit) as e:
            sp.main(["--cases", "full", "--rows", bad, "--out", str(tmp_path)])
        assert e.value.code == 2 and "--rows" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        sp.main(["--cases", "csv", "--rows", "", "--out", str(tmp_path)])
    assert e.value.code == 2 and "--rows needs --cases full" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        sp.main(["--update", str(tmp_path / "none.csv"), "--out", str(tmp_path)])
    assert e.value.code == 2 and "--update" in capsys.readouterr().err
