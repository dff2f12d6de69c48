"""Certified worst phase and delay margins over an operator box (analysis.robust_rotation).

References independent of the branch and bound: the closed-form cubic of
the pure-mass tick loop (its loop L = T a g z^2 / (z^2 (z - 1) + T h z^2 +
mu (z - 1)^2), crossovers by dense evaluation and bisection over a dense
mass grid); analysis.margins at single operators (Schur-form frequency
response, its own crossover search); the certificate refused when asked
for more than a real operator has.
"""

import functools
import itertools
import math
import warnings

import numpy as np
import pytest
from _families import PURE_MASS_TICK, pure_mass_tick_family
from _once import once

from analysis import margins, robust_bnb, robust_rotation
from analysis.stability import _design

T = 1 / 300
TICK = dict(sensor_period=T, sensor_latency=T)


def _point(task, k_d, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = margins(task, "human", k_d=k_d, python_control=False, **kw)
    return abs(m.phase_margin_deg), m.delay_margin_s


def test_pure_mass_tick_loop_phase_and_delay_against_the_closed_form():
    # no delays, a pure-mass arm M in 0.5-1 kg: p = z^2 (z - 1) + (Ta g + Th) z^2
    # + mu (z - 1)^2, mu = c c_tau M / T, so L = Ta g z^2 / (z^2 (z-1) + Th z^2
    # + mu (z-1)^2); PM = min over crossovers |180 + angle L|, DM = lag / w_c
    kw = PURE_MASS_TICK
    d, box, fam = pure_mass_tick_family()
    k_d = 0.3
    g = k_d / (1 - k_d)
    res = robust_rotation.worst_margins(fam, k_d, T)
    c, ct = d["c"], d["c_tau"]
    ta = T * c * (1 - ct) * d["force"] * d["error_scale"]
    th = T * c * ct * d["human_gain"]
    w = np.linspace(1e-6, np.pi, 20001)
    z = np.exp(1j * w)
    pms, dms = [], []
    for M in np.linspace(0.5, 1.0, 101):
        mu = c * ct * M / T
        L = ta * g * z**2 / (z**2 * (z - 1) + th * z**2 + mu * (z - 1) ** 2)
        h = np.abs(L) - 1
        idx = np.nonzero(np.sign(h[:-1]) != np.sign(h[1:]))[0]
        pm, dm = math.inf, math.inf
        for i in idx:
            lo, hi = w[i], w[i + 1]
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                zm = np.exp(1j * mid)
                Lm = ta * g * zm**2 / (zm**2 * (zm - 1) + th * zm**2 + mu * (zm - 1) ** 2)
                if (abs(Lm) - 1 > 0) == (h[i] > 0):
                    lo = mid
                else:
                    hi = mid
            ang = np.angle(-Lm)
            pm = min(pm, abs(math.degrees(ang)))
            dm = min(dm, (ang % (2 * np.pi)) / (mid / T))
        pms.append(pm)
        dms.append(dm)
    for key, ref in (("phase", min(pms)), ("delay", min(dms))):
        r = res[key]
        assert r["certified"] and r["lower"] <= ref <= r["upper"] + 1e-9 * ref
        assert r["upper"] - r["lower"] <= 1.1e-3 * r["upper"]
    # the upper ends are real operators' margins (analysis.margins at them)
    pm_w, _ = _point("path", k_d, **kw, **res["phase"]["operator"])
    _, dm_w = _point("path", k_d, **kw, **res["delay"]["operator"])
    assert pm_w == pytest.approx(res["phase"]["upper"], rel=1e-9)
    assert dm_w == pytest.approx(res["delay"]["upper"], rel=1e-9)


def test_lifted_box_with_filter_against_point_margins():
    # the paper's lifted path with a 10 Hz filter, arm mass 0.5-1.5 kg at
    # 2 N s/m, 100 N/m: every operator's own margins are at least the proved
    # bounds, and the upper ends are real operators'
    kw = dict(force_filter_hz=10.0, arm_damping=2.0, arm_stiffness=100.0)
    d = _design("path", "human", kw, func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 1.5)}
    fam = robust_bnb.family("path", "human", d, ("arm_mass",), box)
    k_d = 0.1
    res = robust_rotation.worst_margins(fam, k_d, 10 * T)
    assert res["phase"]["certified"] and res["delay"]["certified"]
    rng = np.random.default_rng(5)
    for M in np.concatenate([[0.5, 1.5], rng.uniform(0.5, 1.5, 6)]):
        pm, dm = _point("path", k_d, arm_mass=M, **kw)
        assert pm >= res["phase"]["lower"] and dm >= res["delay"]["lower"]
    pm_w, _ = _point("path", k_d, **kw, **res["phase"]["operator"])
    _, dm_w = _point("path", k_d, **kw, **res["delay"]["operator"])
    assert pm_w == pytest.approx(res["phase"]["upper"], rel=1e-8)
    assert dm_w == pytest.approx(res["delay"]["upper"], rel=1e-8)


def test_a_bound_above_a_real_operators_margin_is_refused():
    d = _design("path", "human", TICK, func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 1.0), "arm_damping": (2.0, 50.0)}
    fam = robust_bnb.family("path", "human", d, tuple(box), box)
    g = 0.3 / 0.7
    pm, dm = _point("path", 0.3, arm_mass=1.0, arm_damping=2.0, **TICK)   # a vertex

    def phase_of(u):
        return robust_rotation._point_margins(fam, u, g, T)[0]

    def delay_of(u):
        return robust_rotation._point_margins(fam, u, g, T)[1]

    for arc, of, bound in ((robust_rotation._phase_arc(g, math.radians(pm * 1.01)),
                            phase_of, pm * 1.01),
                           (robust_rotation._delay_arc(g, dm * 1.01 / T), delay_of,
                            dm * 1.01)):
        r = robust_rotation.certify_arc(fam, arc, of, bound)
        assert not r["certified"] and r["counter"] is not None and r["counter"][1] < bound


def test_box_margins_gate_and_cli_say_certified(tmp_path, capsys, monkeypatch):
    from analysis import robust
    from analysis.gate import check_design, load_designs
    from scripts.margins import main

    # the library, the three gate designs and the command line ask for the
    # same box margins: computed once (a call with other arguments computes)
    monkeypatch.setattr(robust, "robust_margins", functools.partial(once, robust.robust_margins))
    m = margins("path", "human", k_d=0.3, arm_mass=(0.5, 1.0), arm_damping=2.0, **TICK)
    assert m.proved == {"phase_margin_deg": True, "delay_margin_s": True,
                        "disk_margin": True}
    lo, hi = m.phase_margin_bounds
    # the end 1 kg (2 N s/m) has the smallest sampled margin: a real operator
    pm_v, dm_v = _point("path", 0.3, arm_mass=1.0, arm_damping=2.0, **TICK)
    assert lo <= pm_v and hi <= pm_v + 1e-9 and hi - lo <= 1.1e-3 * hi
    assert m.delay_margin_bounds[0] <= dm_v
    js = m.to_dict()
    assert js["proved"]["phase_margin_deg"] and js["phase_margin_bounds"] == [lo, hi]
    f = tmp_path / "box.toml"
    text = ("[[design]]\nname = '{n}'\ntask = 'path'\nuser = 'human'\nk_d = 0.3\n"
            f"sensor_period = {T!r}\nsensor_latency = {T!r}\n"
            "arm_mass = [0.5, 1.0]\narm_damping = 2.0\n"
            "[design.requirements]\nmin_phase_margin_deg = {p}\n")
    f.write_text(text.format(n="pass", p=0.99 * lo) + text.format(n="open", p=0.5 * (lo + hi))
                 + text.format(n="fail", p=1.01 * hi))
    d_pass, d_open, d_fail = load_designs(str(f)).designs
    assert check_design(d_pass).passed
    c = check_design(d_open)
    assert not c.passed and "not proved" in c.failures[0] and "certified worst" in c.failures[0]
    c = check_design(d_fail)
    assert not c.passed and "<" in c.failures[0]
    assert main(["--task", "path", "--user", "human", "--k-d", "0.3",
                 "--sensor-period", repr(T), "--sensor-latency", repr(T),
                 "--arm-mass", "0.5:1.0", "--arm-damping", "2"]) == 0
    out = capsys.readouterr().out
    assert out.count("NOT proved") == 0 and out.count("certified: in [") == 3


def test_no_crossover_anywhere_is_certified_infinite():
    # the paper's cone with a 2 Hz filter at k_d 0.5 over 0.5-3 kg: |L| < 1 at
    # every frequency for the vertices (analysis.margins: no gain crossover);
    # the full circle of rotations is excluded for the whole box
    kw = dict(force_filter_hz=2.0, arm_damping=2.0, arm_stiffness=100.0)
    d = _design("rcm", "human", kw, func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 3.0)}
    fam = robust_bnb.family("rcm", "human", d, ("arm_mass",), box)
    res = robust_rotation.worst_margins(fam, 0.5, T)
    for key in ("phase", "delay"):
        assert res[key]["certified"] and res[key]["lower"] == math.inf
    for M in box["arm_mass"]:
        assert _point("rcm", 0.5, arm_mass=M, **kw) == (math.inf, math.inf)
    # at k_d 0.99 there are crossovers: finite brackets
    res = robust_rotation.worst_margins(fam, 0.99, T)
    assert res["phase"]["certified"] and math.isfinite(res["phase"]["upper"])


def test_disk_margin_over_a_tick_rate_box_against_point_disk_margins():
    # the worst balanced disk margin over a tick-rate box, bracketed with the
    # disc of gains cut into angular sectors: the upper end is
    # analysis.margins' disk margin at the returned operator (an independent
    # route: Schur form, 4096 frequencies, scalar refinement), and no vertex
    # or interior operator is below the proved lower end
    d = _design("path", "human", TICK, func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 1.0), "arm_damping": (2.0, 50.0)}
    fam = robust_bnb.family("path", "human", d, tuple(box), box)
    r = robust_rotation.worst_margins(fam, 0.3, T, which=("disk",))["disk"]
    assert r["certified"] and r["upper"] - r["lower"] <= 1.001e-3 * r["upper"]
    at = margins("path", "human", k_d=0.3, python_control=False, **TICK, **r["operator"])
    assert at.disk_margin == pytest.approx(r["upper"], rel=1e-6)
    ops = [dict(zip(box, v)) for v in itertools.product(*box.values())]
    ops += [dict(arm_mass=0.71, arm_damping=9.0), dict(arm_mass=0.93, arm_damping=31.0)]
    vals = [margins("path", "human", k_d=0.3, python_control=False, **TICK, **op).disk_margin
            for op in ops]
    assert min(vals) >= r["lower"] and min(vals) >= r["upper"] - 1e-9


@pytest.mark.slow  # ~5 s: a 3-axis lifted branch and bound (~200 cells) and 6 lifted margins
def test_disk_margin_over_the_lifted_box_against_point_disk_margins():
    # the lifted 3-axis box the fixed-disc attempt left undecided at 4000
    # cells: certified, its worst operator interior (about 1.32 kg); the
    # point disk margins (analysis.margins) at the returned operator, at
    # vertices and at interior operators against the bracket
    import symbolic

    box = {"arm_mass": (0.5, 1.5), "arm_damping": (2.0, 50.0), "arm_stiffness": (100.0, 1000.0)}
    d = _design("path", "human", {}, func="test", exclude=("k_d",))
    fam = robust_bnb.family("path", "human", d, tuple(box), box)
    dt = symbolic.plant_arrays("path", "human", k_d=0.1, **{**d, **{a: box[a][0] for a in box}}).dt
    r = robust_rotation.worst_margins(fam, 0.1, dt, which=("disk",))["disk"]
    assert r["certified"] and r["upper"] - r["lower"] <= 1.001e-3 * r["upper"]
    assert 0.6 < r["operator"]["arm_mass"] < 1.4
    at = margins("path", "human", k_d=0.1, python_control=False, **r["operator"])
    assert at.disk_margin == pytest.approx(r["upper"], rel=1e-6)
    ops = [dict(arm_mass=M, arm_damping=2.0, arm_stiffness=100.0) for M in (0.5, 1.0, 1.5)]
    ops += [dict(arm_mass=1.2, arm_damping=20.0, arm_stiffness=500.0),
            dict(arm_mass=1.45, arm_damping=2.0, arm_stiffness=1000.0)]
    vals = [margins("path", "human", k_d=0.1, python_control=False, **op).disk_margin
            for op in ops]
    assert min(vals) >= r["lower"]


def test_one_bracket_over_several_delays_is_the_worst_delay_bracket():
    # worst_margins_common over the families of three human delays against
    # each delay's own bracket (worst_margins) and the point margins
    # (analysis.margins) of the delay and operator it returns
    d = _design("path", "human", TICK, func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 1.0)}
    fams = [robust_bnb.family("path", "human", dict(d, human_delay=k * T), tuple(box), box)
            for k in (2, 3, 4)]
    res = robust_rotation.worst_margins_common(fams, 0.3, T, which=("phase", "delay"))
    own = [robust_rotation.worst_margins(f, 0.3, T) for f in fams]
    for key, col in (("phase", 0), ("delay", 1)):
        r = res[key]
        ups = [o[key]["upper"] for o in own]
        assert r["certified"] and r["lower"] <= min(o[key]["lower"] for o in own)
        assert r["upper"] == pytest.approx(min(ups), rel=1e-3)
        assert ups[r["family"]] == pytest.approx(min(ups), rel=1e-3)
        k = (2, 3, 4)[r["family"]]
        pm, dm = _point("path", 0.3, human_delay=k * T, **{**TICK, **r["operator"]})
        assert (pm, dm)[col] == pytest.approx(r["upper"], rel=1e-6)
