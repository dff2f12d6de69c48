"""Coupled m x m fixtures through the scalar analyses (analysis/coupled.py).

The helix tube (built-in ``"tube"``: radius 0.05 mm, pitch 2 mm/rad; its
error frame turns at 4 rad/s about the tangent, so the two error components
couple) through stable_kd_intervals, margins, kd_root_locus, gain_map,
recommend_kd, the gate and the command lines.  References, each independent
of the route under test:

* the stable k_d set against the spectral radius of the closed-loop matrix
  (``fixture_mimo_arrays(kind="closed")``, assembled apart from the loop form
  the crossings come from) on a dense k_d grid and just either side of each
  end; the simulator's growth rate crosses zero within 1 % of this boundary
  (tests/test_fixture_mimo.py::test_helix_tube_coupled_loop_against_the_simulator);
* the gain margins against the radius of the closed loop with the gain
  scaled (every channel, or one channel) just below and above the margin;
* the phase margins against the eigenvalues of the closed loop with one
  channel rotated by ``e^{-j PM}`` (a root on the unit circle there, none
  outside at 0.98 PM);
* the root locus against the eigenvalues of the closed-loop matrices.

The tube's sympy derivation takes ~4 s (perfect user) once per process (the
module-scoped fixture); the tests that need it are marked slow where they
take longer than ~3 s on their own.
"""

import json
import math

import numpy as np
import pytest

from analysis import kd_root_locus, margins, stable_intervals, stable_kd_intervals
from analysis.coupled import is_coupled
from models.fixtures.registry import as_task, resolve_fixture
from models.params import paper_design
from symbolic.fixture_mimo import fixture_mimo_arrays

from _programs import program

_PARAMS = ("--fixture-param", "radius=5e-5", "--fixture-param", "pitch=0.002")


@pytest.fixture(scope="module")
def tube():
    # the instance the CLIs' --task tube --fixture-param radius=5e-5
    # --fixture-param pitch=0.002 and the gate's fixture_params resolve to
    t = resolve_fixture("tube", {"radius": 5e-5, "pitch": 0.002})
    assert is_coupled(t, "perfect")  # derives it once
    return t


def _kw(user="perfect"):
    kw = paper_design("path", user)
    kw.pop("k_d")
    return kw


def _rho_closed(tube, k_d, user="perfect", **extra):
    pa = fixture_mimo_arrays(tube, user, kind="closed", k_d=np.asarray(k_d, float),
                             **{**_kw(user), **extra})
    return np.max(np.abs(np.linalg.eigvals(pa.A)), axis=-1)


def _loop(tube, k_d, user="perfect"):
    pa = fixture_mimo_arrays(tube, user, kind="loop", k_d=k_d, **_kw(user))
    return pa.A, pa.B, pa.C


def test_the_tube_builtin_is_a_coupled_helix():
    from models.fixtures import Helix

    h = Helix(radius=1e-4, pitch=0.003)
    # torsion p / (R^2 + p^2) and curvature R / (R^2 + p^2) of a helix
    assert h.torsion == pytest.approx(0.003 / (1e-8 + 9e-6), rel=1e-12)
    assert h.curvature == pytest.approx(1e-4 / (1e-8 + 9e-6), rel=1e-12)
    assert h.m == 2 and as_task("tube") is as_task("tube")
    assert not is_coupled("path") and not is_coupled("rcm")
    with pytest.raises(ValueError, match=r"radius=-1 is outside \(0, inf\) m"):
        Helix(radius=-1.0)


@pytest.mark.slow
def test_stable_set_against_closed_loop_eigenvalues(tube):
    st = stable_kd_intervals(tube, "perfect")
    assert st.certified and st.method == "kronecker"
    assert "coupled fixture" in st.note
    (lo, hi), = st.intervals
    assert lo == 0.0 and 0.185 < hi < 0.195  # measured 0.1910785 (line: 0.191743)
    # independent: the closed loop's spectral radius on a dense grid is < 1
    # exactly inside the set, and crosses 1 at its end
    grid = np.linspace(0.002, 0.95, 475)
    rho = _rho_closed(tube, grid)
    far = np.abs(grid - hi) > 2e-3
    assert np.array_equal((rho < 1.0)[far], ((grid > lo) & (grid < hi))[far])
    r_in, r_out = _rho_closed(tube, [hi - 1e-8, hi + 1e-8])
    assert r_in < 1.0 < r_out
    # the stable set of another parameter: the uncertified grid, said so
    with pytest.warns(Warning, match="not affine and rank one in force"):
        sf = stable_intervals("force", tube, "perfect", k_d=0.05, grid_size=40)
    assert not sf.certified and sf.note.startswith("NOT certified")
    assert sf.intervals and sf.intervals[0][0] == 0.0


@pytest.mark.slow
def test_margins_against_scaled_and_rotated_closed_loops(tube):
    kd = 0.05
    m = margins(tube, "perfect", k_d=kd)
    assert m.stable and m.verified and m.mimo is not None
    g = kd / (1 - kd)
    c = m.checks
    # the common factor: every channel's gain times gm puts a root on the circle
    common = c["common_gain_margin"]
    k_of = lambda f: f * g / (1 + f * g)  # noqa: E731
    r = _rho_closed(tube, [k_of(common * (1 - 1e-7)), k_of(common * (1 + 1e-7))])
    assert r[0] < 1.0 < r[1]
    assert m.gain_margin == min([common] + c["loop_at_a_time_gain_margins"])
    A, B, C = _loop(tube, kd)
    for i in range(2):
        def closed(factor):
            d = np.ones(2, dtype=complex)
            d[i] = factor
            return np.linalg.eigvals(A - B @ np.diag(d) @ C)
        gm = c["loop_at_a_time_gain_margins"][i]
        assert np.max(np.abs(closed(gm * (1 - 1e-6)))) < 1.0 < np.max(np.abs(closed(
            gm * (1 + 1e-6))))
        pm = math.radians(c["loop_at_a_time_phase_margins_deg"][i])
        lam = closed(np.exp(-1j * pm))
        assert np.min(np.abs(np.abs(lam) - 1.0)) < 1e-7
        assert np.max(np.abs(closed(np.exp(-1j * 0.98 * pm)))) < 1.0
    # the phase margin: the smaller of loop at a time and every channel
    # rotated together (audit3: 69.49 deg here, against 85.13 loop at a time)
    pmc = math.radians(c["common_phase_margin_deg"])
    rot = lambda t: np.linalg.eigvals(A - np.exp(-1j * t) * B @ C)  # noqa: E731
    assert np.max(np.abs(rot(pmc * (1 - 1e-7)))) < 1.0 < np.max(np.abs(rot(pmc * (1 + 1e-7))))
    assert m.phase_margin_deg == min(c["loop_at_a_time_phase_margins_deg"]
                                     + [c["common_phase_margin_deg"]])
    assert m.phase_margin_deg < min(c["loop_at_a_time_phase_margins_deg"])
    # the delay margin: the loop-at-a-time one, or capped by a whole servo
    # tick count that makes the closed loop unstable (the frame turns during
    # a real delay; test_delay_margin_is_that_of_a_delay_in_the_turning_frame)
    T = _kw()["servo_period"]
    assert m.delay_margin_s == (T * c["delay_ticks_unstable"] if "delay_ticks_unstable" in c
                                else min(c["loop_at_a_time_delay_margins_s"]))
    assert m.delay_margin_s <= min(c["loop_at_a_time_delay_margins_s"])
    # the multiloop disk margin is at most every loop-at-a-time one
    assert m.disk_margin <= min(c["loop_at_a_time_disk_margins"]) * (1 + 1e-9)
    d = m.to_dict()
    assert d["verified"] and len(d["mimo"]["loop_at_a_time"]) == 2
    assert d["mimo"]["disk"]["alpha"] == pytest.approx(m.disk_margin)
    # an unstable design has no margins, and says so
    u = margins(tube, "perfect", k_d=0.3)
    assert not u.stable and u.gain_margin is None and not u.verified


@pytest.mark.slow  # ~2.5 s: a bisection over 7 servo delays of the lifted 2-channel loop
def test_delay_margin_is_that_of_a_delay_in_the_turning_frame(tube):
    """audit2: the loop-at-a-time delay margin (one channel delayed in the
    error frame) was 0.1999 s at the default design, but a real delay holds
    both channels' corrections while the frame turns: 49 extra servo ticks
    (0.1633 s) make the closed loop unstable.  Reference: the straight line,
    of which the helix tube is a parallel-transported copy (README), whose
    scalar delay margin (frequency domain) is 0.16227 s; the closed loop with
    one tick less than the reported margin is stable."""
    m = margins(tube, "perfect")
    line = margins("line", "perfect", python_control=False)
    T = _kw()["servo_period"]
    assert m.delay_margin_s <= line.delay_margin_s + T
    assert m.delay_margin_s < 0.9 * m.checks["loop_at_a_time_delay_margin_s_min"]
    k = round(m.delay_margin_s / T)
    r = [float(np.squeeze(_rho_closed(tube, 0.055, servo_delay=T * (1 + j)))) for j in (k - 1, k)]
    assert r[0] < 1.0 <= r[1]
    assert "not a delay margin of this loop" in m.to_dict()["checks"]["delay_ticks_method"]


@pytest.mark.slow
def test_root_locus_poles_are_the_closed_loop_eigenvalues(tube):
    grid = np.array([0.02, 0.1, 0.18, 0.2, 0.4])
    rl = kd_root_locus(tube, "perfect", k_d=grid)
    assert rl.method == "eigvals"
    st = stable_kd_intervals(tube, "perfect")
    kd_star = st.intervals[0][1]
    assert [k for k, _ in rl.crossings] == pytest.approx([kd_star], abs=1e-12)
    pa = fixture_mimo_arrays(tube, "perfect", kind="closed", k_d=rl.k_d, **_kw())
    lam = np.linalg.eigvals(pa.A)
    for P, L in zip(rl.poles, lam):
        assert np.max(np.min(np.abs(P[:, None] - L[None, :]), axis=1)) < 1e-9
    off = np.isin(rl.k_d, grid)  # the crossing itself is added to the grid
    assert np.array_equal(rl.stable[off], ((rl.k_d > 0) & (rl.k_d < kd_star))[off])


def test_ranges_of_other_keywords_on_a_coupled_fixture_are_refused(tube):
    # operator ranges are taken (tests/test_coupled_box.py); a range of a
    # keyword that takes none is refused, naming it
    with pytest.raises(ValueError, match=r"needs scalar parameters \(force=\(1.0, 2.0\)"):
        stable_kd_intervals(tube, "perfect", force=(1.0, 2.0))
    with pytest.raises(TypeError, match=r"c_tau=\(0.2, 0.4\)"):
        margins(tube, "perfect", c_tau=(0.2, 0.4))


@pytest.mark.slow
def test_command_lines_take_the_tube(tube, capsys, tmp_path):
    st = stable_kd_intervals(tube, "perfect")
    kd_star = st.intervals[0][1]
    assert program("stable_kd.py").main(["--task", "tube", *_PARAMS, "--user", "perfect",
                                       "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["task"]["coupled"] and d["certified"]
    assert d["intervals"][0][1] == pytest.approx(kd_star, abs=1e-12)
    mg = program("margins.py")
    assert mg.main(["--task", "tube", *_PARAMS, "--user", "perfect", "--k-d", "0.05"]) == 0
    text = capsys.readouterr().out
    assert "a coupled 2 x 2 loop" in text and "channel 1 (others closed)" in text
    assert "multiloop disk" in text
    assert mg.main(["--task", "tube", *_PARAMS, "--user", "perfect", "--k-d", "0.05",
                    "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    ref = margins(tube, "perfect", k_d=0.05)
    assert d["gain_margin"] == pytest.approx(ref.gain_margin, rel=1e-12)
    assert len(d["mimo"]["loop_at_a_time"]) == 2 and d["verified"]
    # an unstable design: UNSTABLE first, exit 1 with --require-stable
    assert mg.main(["--task", "tube", *_PARAMS, "--user", "perfect", "--k-d", "0.3",
                    "--require-stable"]) == 1
    cap = capsys.readouterr()
    assert cap.out.startswith("UNSTABLE") and "UNSTABLE" in cap.err
    assert program("root_locus.py").main(["--task", "tube", *_PARAMS, "--user", "perfect",
                                        "--n", "20", "--out", str(tmp_path / "rl.png")]) == 0
    assert (tmp_path / "rl.png").stat().st_size > 1000
    capsys.readouterr()
    gm = program("gain_map.py")
    assert gm.main(["--task", "tube", *_PARAMS, "--user", "perfect", "--x", "force", "1", "4", "3",
                    "--y", "k_d", "0.01", "0.3", "6", "--out", str(tmp_path),
                    "--no-progress", "--workers", "1"]) == 0
    capsys.readouterr()
    b = json.loads((tmp_path / "gain_map_fixture_tube_perfect_boundary.json").read_text())
    assert "NOT certified" not in b["boundary_method"]
    for col in b["boundary"]:  # each column's end against the closed-loop radius
        (lo, hi), = col["pieces"]
        pa = fixture_mimo_arrays(tube, "perfect", kind="closed", **dict(
            _kw(), force=col["x"], k_d=np.array([hi - 1e-7, hi + 1e-7])))
        r = np.max(np.abs(np.linalg.eigvals(pa.A)), axis=-1)
        assert lo == 0.0 and r[0] < 1.0 < r[1]


@pytest.mark.slow
def test_gate_takes_the_tube(tube, tmp_path):
    from analysis.gate import check_designs, load_designs

    path = tmp_path / "tube.toml"
    path.write_text(
        "[requirements]\nmin_gain_margin = 2.0\nmin_phase_margin_deg = 45.0\n\n"
        "[[design]]\nname = \"helix\"\nfixture = \"tube\"\n"
        "fixture_params = { radius = 5e-5, pitch = 0.002 }\nuser = \"perfect\"\n"
        "k_d = 0.05\n\n"
        "[[design]]\nname = \"helix, fast\"\nfixture = \"tube\"\nuser = \"perfect\"\n"
        "fixture_params = { pitch = 0.002, radius = 5e-5 }\nk_d = 0.12\n")
    ok, fast = check_designs(load_designs(str(path)))
    assert ok.passed and not fast.passed
    # the failing design: its common gain margin from the closed-loop radius
    # (bisection on the factor f with every channel scaled) is below 2
    g = 0.12 / 0.88
    lo_f, hi_f = 1.0, 4.0
    for _ in range(40):
        mid = 0.5 * (lo_f + hi_f)
        kd = mid * g / (1 + mid * g)
        lo_f, hi_f = (mid, hi_f) if _rho_closed(tube, [kd])[0] < 1.0 else (lo_f, mid)
    assert fast.gain_margin <= lo_f * (1 + 1e-9) and lo_f < 2.0
    assert any(f.startswith("gain margin") for f in fast.failures)
    with pytest.raises(ValueError, match=r"key 'fixture'.*radius=-1 is outside"):
        path.write_text(path.read_text().replace("radius = 5e-5", "radius = -1.0"))
        load_designs(str(path))


@pytest.mark.slow
def test_recommend_kd_on_the_tube_meets_its_requirements(tube):
    from analysis import recommend_kd

    d = recommend_kd(tube, "perfect", force_range=(1.0, 3.0), n_forces=2,
                     min_phase_margin_deg=45.0)
    assert d.feasible and d.gain_margin >= 2.0 * (1 - 1e-9)
    # independent: at the recommended k_d the closed loop is stable at every
    # force of the range, and with every channel's gain doubled too (the
    # common gain margin >= 2) up to within 1e-6
    F = np.linspace(1.0, 3.0, 9)
    g = d.k_d / (1 - d.k_d)
    for f, expect in ((1.0, True), (2.0 * (1 - 1e-6), True)):
        kd = f * g / (1 + f * g)
        pa = fixture_mimo_arrays(tube, "perfect", kind="closed", **dict(
            _kw(), force=F, k_d=kd))
        assert np.all(np.max(np.abs(np.linalg.eigvals(pa.A)), axis=-1) < 1.0) == expect
    assert d.phase_margin_deg >= 45.0
