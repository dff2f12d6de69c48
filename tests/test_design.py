"""Tests of analysis.design: margin-constrained k_d and force scheduling.

Reference values are closed forms of the perfect user without delays
(``e[k+1] = (1 - T a) e[k]``, ``L(z) = T a / (z - 1)``):

* ``GM = 2 / (T a)``, ``PM = 90 deg - asin(T a / 2)``,
  ``DM = T (pi/2 - asin(T a / 2)) / (2 asin(T a / 2))`` (s; the phase
  margin over the crossover frequency ``2 asin(T a / 2) / T``);
* ``rho(F) = |1 - T a(F)|``, minimax over ``[F_1, F_2]`` at
  ``T (a_1 + a_2) = 2`` with ``rho = (F_2 - F_1) / (F_2 + F_1)``;

and the scaling ``a = c (1 - c_tau) F s g`` of the derivation, checked on
:func:`symbolic.plant_arrays`.
"""

import math

import numpy as np
import pytest

from analysis.design import kd_schedule, recommend_kd
from models.params import paper_design

T = 1.0 / 300.0
#: The paper's path at the servo rate without delays (no latency, error
#: sampled every tick): e[k+1] = (1 - T a) e[k], a = c (1 - c_tau) F s g.
PATH_N1 = dict(servo_delay=0.0, sensor_period=T, sensor_latency=0.0)
A_PER_F = 0.004 * (1 - 0.3) * 22360.679774997898  # a / (F g), 1/(N s)


def _kd_for(Ta, F):
    """k_d giving T a = Ta at force F (path, perfect user, PATH_N1)."""
    g = Ta / (T * A_PER_F * F)
    return g / (1.0 + g)


CASES = [
    # (requirements, force range (N), T a at F_max, rho, binding); see the
    # module docstring for the closed forms
    (dict(min_gain_margin=2.0, min_phase_margin_deg=45.0), (1.0, 4.0),
     1.0, 1.0 - 1.0 / 4.0, "gain margin"),
    (dict(min_gain_margin=1.2, min_phase_margin_deg=45.0), (1.0, 2.0),
     2 * 2.0 / 3.0, (2.0 - 1.0) / 3.0, "convergence"),
    (dict(min_gain_margin=1.2, min_phase_margin_deg=50.0), (1.0, 2.0),
     2 * math.cos(math.radians(50)), 1 - math.cos(math.radians(50)),
     "phase margin"),
    # DM >= 2 T: (pi/2 - x) / (2x) = 2 at x = pi/10, T a = 2 sin(pi/10)
    (dict(min_gain_margin=1.2, min_phase_margin_deg=45.0,
          min_delay_margin_s=2 * T), (1.0, 2.0),
     2 * math.sin(math.pi / 10), 1 - math.sin(math.pi / 10),
     "delay margin"),
]


@pytest.mark.slow
@pytest.mark.parametrize("req, frange, Ta2, rho, binding", CASES)
def test_recommend_closed_forms(req, frange, Ta2, rho, binding):
    d = recommend_kd("path", "perfect", force_range=frange, n_forces=5,
                     **PATH_N1, **req)
    assert d.feasible and d.binding == binding
    assert d.k_d == pytest.approx(_kd_for(Ta2, frange[1]), rel=1e-7)
    assert d.spectral_radius == pytest.approx(rho, rel=1e-6)
    assert d.worst_rho_force in frange
    assert d.convergence_time_s == pytest.approx(
        T * math.log(100) / -math.log(rho), rel=1e-6)
    # worst margins at F_max, equal to the closed forms there
    assert d.worst_case_at_max_force
    assert d.gain_margin == pytest.approx(2 / Ta2, rel=1e-6)
    assert d.phase_margin_deg == pytest.approx(
        90 - math.degrees(math.asin(Ta2 / 2)), rel=1e-6)
    x = math.asin(Ta2 / 2)
    assert d.delay_margin_s == pytest.approx(T * (math.pi / 2 - x) / (2 * x),
                                             rel=1e-6)
    assert d.gain_margin >= req["min_gain_margin"] * (1 - 1e-9)
    assert d.phase_margin_deg >= req["min_phase_margin_deg"]


def test_recommend_single_force_is_deadbeat():
    # one force: the fastest design is T a = 1 (rho = 0, e reaches 0 in one
    # tick), allowed when GM = 2 / (T a) = 2 meets the requirement
    d = recommend_kd("path", "perfect", force_range=(2.0, 2.0),
                     min_gain_margin=1.5, **PATH_N1)
    assert d.feasible and d.binding == "convergence"
    assert d.k_d == pytest.approx(_kd_for(1.0, 2.0), rel=1e-8)
    assert d.spectral_radius < 1e-7
    assert d.gain_margin == pytest.approx(2.0, rel=1e-7)


@pytest.mark.slow
def test_gain_margin_scales_inversely_with_force():
    # L_F = (F / F_max) L_{F_max}: GM(F) F is the same at every grid force
    d = recommend_kd("path", "perfect", force_range=(1.0, 4.0), n_forces=4)
    assert d.feasible
    prod = [m.gain_margin * F for m, F in zip(d.margins, d.forces)]
    assert np.allclose(prod, prod[0], rtol=1e-9)
    assert d.worst_force["gain_margin"] == 4.0


def test_recommend_infeasible_without_fixture_loop():
    # c_tau = 1 removes the fixture loop: a = 0 for every k_d
    d = recommend_kd("path", "perfect", force_range=(1.0, 4.0), c_tau=1.0,
                     **PATH_N1)
    assert not d.feasible and d.k_d is None
    assert "no fixture loop" in d.reason


def test_recommend_bad_input():
    with pytest.raises(ValueError, match="force_range"):
        recommend_kd("rcm", "perfect", force_range=(0.4, 0.1))
    with pytest.raises(ValueError, match="min_gain_margin"):
        recommend_kd("rcm", "perfect", min_gain_margin=0.5)
    with pytest.raises(ValueError, match="min_phase_margin_deg"):
        recommend_kd("rcm", "perfect", min_phase_margin_deg=200.0)
    with pytest.raises(ValueError, match="min_delay_margin_s"):
        recommend_kd("rcm", "perfect", min_delay_margin_s=-1.0)
    with pytest.raises(ValueError, match="n_forces"):
        recommend_kd("rcm", "perfect", n_forces=1)
    with pytest.raises(TypeError, match="k_d"):
        recommend_kd("rcm", "perfect", k_d=0.5)
    with pytest.raises(TypeError, match="forse"):
        recommend_kd("rcm", "perfect", forse=0.5)


# --------------------------------------------------------------------------
# force-scheduled k_d
# --------------------------------------------------------------------------
@pytest.mark.parametrize("task, user, tol", [
    ("path", "perfect", 1e-13), ("path", "human", 1e-13),
    # the cone: a plant linearised about the moving reference may multiply
    # each delayed command by a rotation factor kappa(c F T age), within
    # ~1e-4 of 1 here, which adds a small F dependence of its own
    ("rcm", "perfect", 1e-3), ("rcm", "human", 1e-3),
])
def test_plant_depends_on_force_and_kd_only_through_f_times_g(task, user,
                                                              tol):
    import symbolic

    kw = paper_design(task, user, k_d=0.05)
    F0, g0 = kw.pop("force"), 0.05 / 0.95
    del kw["k_d"]
    lam = np.array([0.5, 1.0, 3.0])
    g = g0 / lam  # F g held constant
    A = symbolic.plant_arrays(task, user, force=F0 * lam, k_d=g / (1 + g),
                              **kw).A
    assert np.allclose(A, A[1], rtol=0, atol=tol * np.max(np.abs(A)))
    # negative control: the force alone does change the plant
    B = symbolic.plant_arrays(task, user, force=F0 * lam, k_d=0.05, **kw).A
    assert np.max(np.abs(B - B[1])) > 1e-2 * np.max(np.abs(B))


def test_schedule_closed_form_path():
    # g(F) = a / (c (1 - c_tau) F s); one tick of servo delay at the servo
    # rate: z^2 - z + T a = 0, rho = (1 + sqrt(1 - 4 T a)) / 2 (T a < 1/4)
    F = np.array([0.5, 1.0, 2.0, 4.0])
    kw = dict(PATH_N1, servo_delay=T)
    s = kd_schedule("path", "perfect", forces=F, target=10.0, **kw)
    g = 10.0 / (A_PER_F * F)
    assert np.allclose(s.g, g, rtol=1e-12)
    assert np.allclose(s.k_d, g / (1 + g), rtol=1e-12)
    r = (1 + math.sqrt(1 - 4 * T * 10.0)) / 2
    assert np.allclose(s.spectral_radius, r, rtol=1e-12)
    assert s.max_rho_deviation < 1e-13


def test_schedule_constant_rate_paper_human_path():
    forces = np.linspace(1.0, 4.0, 5)
    s = kd_schedule("path", "human", forces=forces)
    import symbolic

    kw = paper_design("path", "human")
    a, _ = symbolic.loop_gains("path", "human", c=kw["c"], c_tau=kw["c_tau"],
                               k_d=kw["k_d"], force=kw["force"],
                               human_gain=kw["human_gain"],
                               error_scale=kw["error_scale"])
    assert s.loop_gain == pytest.approx(float(a))
    assert s.max_matrix_deviation < 1e-12
    assert np.ptp(s.spectral_radius) < 1e-12
    assert s.dt == pytest.approx(1 / 30)
    # without scheduling the rate changes with the force
    fixed = {k: v for k, v in kw.items() if k != "force"}
    A = symbolic.plant_arrays("path", "human", force=forces, **fixed).A
    rho = np.max(np.abs(np.linalg.eigvals(A)), axis=-1)
    assert np.ptp(rho) > 1e-3


def test_schedule_bad_input():
    with pytest.raises(ValueError, match="forces"):
        kd_schedule("rcm", "perfect", forces=[0.1, 0.0])
    with pytest.raises(ValueError, match="target"):
        kd_schedule("rcm", "perfect", forces=[0.1], target=-1.0)
    with pytest.raises(ValueError, match="c_tau"):
        kd_schedule("rcm", "perfect", forces=[0.1], c_tau=1.0)
    with pytest.raises(TypeError, match="unexpected"):
        kd_schedule("rcm", "perfect", forces=[0.1], gain=1.0)


# ------------------------------------------- the autonomous path's default
def _frame_loop(k_d, F):
    """``T a`` and the frame-rate loop ``L(z) = T a (9 z + 1) / (z^2 (z - 1))``.

    The autonomous path at the defaults (30 Hz camera, one frame of latency,
    one servo tick) closes ``z^3 - z^2 + 9 T a z + T a`` (the lifted model;
    tests/test_gate.py), ``a = c (1 - c_tau) F s g``: an independent closed
    form, evaluated here with numpy only.
    """
    g = k_d / (1.0 - k_d)
    Ta = T * A_PER_F * F * g
    dt = 1.0 / 30.0

    def L(w):
        z = np.exp(1j * w * dt)
        return Ta * (9 * z + 1) / (z ** 2 * (z - 1))

    return Ta, L, dt


@pytest.mark.slow
def test_path_perfect_default_is_the_recommended_stable_design():
    """Regression (issue 10): the autonomous path defaulted to the paper's
    cone gain 0.5, unstable there (spectral radius 1.97)."""
    from scipy.optimize import brentq

    from models.params import DEFAULT_KD, PAPER_KD

    kd = paper_design("path", "perfect")["k_d"]
    assert kd == DEFAULT_KD[("path", "perfect")] == 0.055
    # the other three designs keep the paper's gains
    assert paper_design("rcm", "perfect")["k_d"] == PAPER_KD["perfect"] == 0.5
    assert paper_design("rcm", "human")["k_d"] == 0.08
    assert paper_design("path", "human")["k_d"] == 0.08
    # the old default, by the frame polynomial's roots: 1.968726
    Ta, _, _ = _frame_loop(0.5, 2.0)
    assert max(abs(np.roots([1, -1, 9 * Ta, Ta]))) == pytest.approx(1.968726, abs=1e-6)
    # the new one meets designs/paper.toml's requirements (GM 2, PM 45 deg,
    # DM 50 ms) at the ends and the middle of recommend_kd's 1-4 N range
    for F in (1.0, 2.0, 4.0):
        Ta, L, dt = _frame_loop(kd, F)
        assert max(abs(np.roots([1, -1, 9 * Ta, Ta]))) < 1
        assert (math.sqrt(26) - 5) / Ta >= 2.0          # Jury gain margin
        # |L| falls monotonically on (0, pi/dt): one gain crossover
        wc = brentq(lambda w: abs(L(w)) - 1.0, 1e-9, math.pi / dt * (1 - 1e-9))
        pm = math.pi + np.angle(L(wc))
        assert math.degrees(pm) >= 45.0 and pm / wc >= 0.05
    # 4 N binds: GM 2.038, PM 45.57 deg, DM 54.6 ms
    Ta, L, dt = _frame_loop(kd, 4.0)
    assert (math.sqrt(26) - 5) / Ta == pytest.approx(2.038, abs=1e-3)
    # where the number comes from: recommend_kd with those requirements
    # gives 0.05567 (phase margin at 4 N); the default is it rounded down
    d = recommend_kd("path", "perfect", min_delay_margin_s=0.05)
    assert d.feasible and d.binding == "phase margin"
    assert math.floor(d.k_d * 1000) / 1000 == kd


def test_bracket_limit_returns_the_met_side_of_a_known_limit():
    """brentq on log g (issue 10: it replaced a hand-written secant)."""
    from analysis.design import _G_RTOL, _bracket_limit

    g_star = 3.7
    calls = []

    def smooth(g):  # a margin falling through its requirement at g_star
        calls.append(g)
        return math.log(g_star / g)

    g = _bracket_limit(smooth, 0.5, 40.0)
    assert smooth(g) >= 0.0 and g_star * (1 - 3 * _G_RTOL) <= g <= g_star
    assert len(calls) < 40

    def step(g):  # a jump (a crossover appearing): no secant to follow
        return 1.0 if g <= g_star else -1.0

    g = _bracket_limit(step, 0.5, 40.0)
    assert step(g) >= 0.0 and g_star * (1 - 3 * _G_RTOL) <= g <= g_star
    with pytest.raises(ValueError, match="slack"):
        _bracket_limit(smooth, 5.0, 40.0)


def _unproved_margins(monkeypatch):
    """recommend_kd's margins marked NOT proved (k_d in its piece's end band,
    :attr:`analysis.margins.Margins.proved` False), as audit10 did for
    recommend_controller."""
    import dataclasses

    import analysis.design.recommend as rec

    real = rec._margins_at

    def unproved(*a, **k):
        m = real(*a, **k)
        return dataclasses.replace(m, checks=dict(m.checks, within_end_tolerance=True))

    monkeypatch.setattr(rec, "_margins_at", unproved)


def test_a_point_design_is_proved_only_when_its_verdicts_are(monkeypatch, capsys):
    """recommend_kd's point design had no ``proved`` flag and recommend.py
    printed PROVED for every feasible one (``--require-proved`` exited 0),
    even with every grid force's margins NOT proved.  The deadbeat design
    (one force, T a = 1, closed form above) is proved; the same design with
    its margins marked unproved is feasible and NOT proved, in the object,
    the JSON and the printout, and ``--require-proved`` exits 1."""
    from tests._programs import program

    kw = dict(force_range=(2.0, 2.0), min_gain_margin=1.5, **PATH_N1)
    d = recommend_kd("path", "perfect", **kw)
    assert d.feasible and d.proved and d.proof.startswith("proved")
    _unproved_margins(monkeypatch)
    u = recommend_kd("path", "perfect", **kw)
    assert u.feasible and u.k_d == d.k_d
    assert not u.proved and "margins not proved at 1 of 1 grid forces" in u.proof
    rec = program("recommend.py")
    argv = ["--task", "path", "--user", "perfect", "--force-range", "2:2",
            "--min-gain-margin", "1.5", "--n-forces", "2",
            "--servo-delay", "0", "--sensor-period", repr(T), "--sensor-latency", "0"]
    assert rec.main(argv + ["--require-proved"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("NOT proved: k_d") and "margins not proved" in out
    assert rec.main(argv + ["--json"]) == 0
    import json
    got = json.loads(capsys.readouterr().out)
    res = got.get("result", got)
    assert res["proved"] is False and res["proof"].startswith("NOT proved")


def test_bracket_skips_the_whole_sample_delay_check_and_the_design_is_unchanged(monkeypatch):
    """The phase-margin bracket (_watched_limit) evaluates the margins with
    margins(delay_samples=False): the check walks the extra delay one sample
    at a time and no requirement reads it (paper_figs/README's van Beek
    velocity-loop design spent > 40 min in it).  The design is the same as
    with the full margins everywhere (the closed-form 'phase margin' case
    of CASES); the design's own margins keep the whole-sample figure."""
    import analysis.design.recommend as rec

    kw = dict(force_range=(1.0, 2.0), n_forces=5, min_gain_margin=1.2,
              min_phase_margin_deg=50.0, **PATH_N1)
    seen = []
    real = rec._margins_at

    def spy(task, user, kw_, force, g, delay_samples=True):
        seen.append(delay_samples)
        return real(task, user, kw_, force, g, delay_samples)

    monkeypatch.setattr(rec, "_margins_at", spy)
    new = recommend_kd("path", "perfect", **kw)
    assert new.binding == "phase margin"
    assert False in seen and True in seen  # the bracket ran, and the full margins

    def full(task, user, kw_, force, g, delay_samples=True):
        return real(task, user, kw_, force, g, True)

    monkeypatch.setattr(rec, "_margins_at", full)
    old = recommend_kd("path", "perfect", **kw)
    assert repr(new) == repr(old)
    assert all(m.delay_margin_samples is not None for m in new.margins)


def test_margins_without_the_whole_sample_delay_check():
    """delay_samples=False: every figure the same, delay_margin_samples None
    and the check's note says why; a non-bool refused by name."""
    import dataclasses

    from analysis.margins import margins

    for kw in (dict(k_d=0.1), dict(k_d=0.3, **PATH_N1)):
        a = margins("path", "perfect", python_control=False, **kw)
        b = margins("path", "perfect", python_control=False, delay_samples=False, **kw)
        assert a.delay_margin_samples is not None and b.delay_margin_samples is None
        da, db = dataclasses.asdict(a), dataclasses.asdict(b)
        for key in da:
            if key not in ("delay_margin_samples", "checks"):
                assert repr(da[key]) == repr(db[key]), key
        assert b.checks["delay_samples_method"] == "not computed (delay_samples=False)"
        assert {k: v for k, v in a.checks.items() if not k.startswith("delay_samples")} == \
            {k: v for k, v in b.checks.items() if not k.startswith("delay_samples")}
    with pytest.raises(ValueError, match=r"delay_samples=1 is not one of"):
        margins("path", "perfect", delay_samples=1)
    with pytest.raises(ValueError, match=r"delay_samples='no' is not one of"):
        margins("path", "human", arm_mass=(0.5, 1.0), delay_samples="no")  # a box too
