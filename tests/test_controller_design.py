"""analysis.controller_design: controller settings as design variables.

References: the spectral radius of the closed loop from numpy eigenvalues
of symbolic.plant_arrays (independent of the stable-set code) on both sides
of a located boundary; the ZOH first-order lag in closed form
|beta / (1 - (1 - beta) e^{-j w T})| (DERIVATION.md section 13) against the
hand port of analysis.passivity.
"""

import math

import numpy as np
import pytest

import symbolic
from analysis.controller_design import lag_magnitude, recommend_controller

ARM = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0,
           lever_arm=0.1)  # van Beek et al. 2015


def _rho(**kw):
    A = symbolic.plant_arrays("rcm", "human", kind="closed", **kw).A
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@pytest.mark.parametrize("var,rng", [("force_filter_hz", (10.0, 30.0)),
                                     ("virtual_mass", (2e-3, 2e-2)),
                                     ("velocity_bandwidth_hz", (10.0, 30.0))])
def test_boundary_is_a_crossing_of_the_spectral_radius(var, rng):
    r = recommend_controller("rcm", "human", **{var: rng}, n_values=3,
                             k_d=0.08, force_range=(0.2, 0.2), n_forces=1,
                             min_gain_margin=1.0, full_design=False, **ARM)
    assert len(r.boundaries) == 1
    b = r.boundaries[0]
    from models.params import paper_design

    kw = dict(paper_design("rcm", "human"), k_d=0.08, force=0.2, **ARM)
    low_side = var != "virtual_mass"  # a slower lag is the stable side
    inside = b * (1 - 1e-3) if low_side else b * (1 + 1e-3)
    outside = b * (1 + 1e-3) if low_side else b * (1 - 1e-3)
    assert _rho(**dict(kw, **{var: inside})) < 1.0
    assert _rho(**dict(kw, **{var: outside})) > 1.0
    # the feasible side of the table agrees
    vals = np.array(r.values)
    ok = np.array(r.feasible)
    if low_side:
        assert np.all(ok == (vals < b))
    else:
        assert np.all(ok == (vals > b))


def test_cost_is_the_closed_form_lag():
    from models.params import paper_design

    kw = paper_design("path", "human")
    T, c = kw["servo_period"], kw["c"]
    r = recommend_controller("path", "human", force_filter_hz=(1.0, 20.0),
                             n_values=3, full_design=False,
                             operator_frequency_hz=3.0)
    w = 2 * math.pi * 3.0
    for f, ratio, fac in zip(r.values, r.admittance_ratio, r.force_factor):
        ref = lag_magnitude(1 - math.exp(-2 * math.pi * f * T), w, T)
        assert ratio == pytest.approx(ref, rel=1e-9)
        assert fac == pytest.approx(1 / ref, rel=1e-9)
    r = recommend_controller("path", "human", virtual_mass=(0.1, 2.0),
                             n_values=3, full_design=False,
                             acceleration=0.5)
    w = 2 * math.pi * 2.0
    for m, ratio, fi in zip(r.values, r.admittance_ratio, r.inertial_force):
        ref = lag_magnitude(1 - math.exp(-T / (m * c)), w, T)
        assert ratio == pytest.approx(ref, rel=1e-9)
        assert fi == pytest.approx(0.5 * m)
    # continuous-time limit of the lag: 1/sqrt(1 + (w tau)^2) for w T << 1
    tau = 0.05
    assert lag_magnitude(1 - math.exp(-1e-5 / tau), 10.0, 1e-5) == \
        pytest.approx(1 / math.sqrt(1 + (10 * tau) ** 2), rel=1e-6)
    assert r.table().count("\n") == 3


def test_bad_input():
    with pytest.raises(TypeError, match="exactly one"):
        recommend_controller("path", "human")
    with pytest.raises(TypeError, match="exactly one"):
        recommend_controller("path", "human", force_filter_hz=(1, 2),
                             virtual_mass=(1, 2))
    with pytest.raises(ValueError, match="force_filter_hz"):
        recommend_controller("path", "human", force_filter_hz=(3.0, 1.0))
    with pytest.raises(ValueError, match="operator_frequency_hz"):
        recommend_controller("path", "human", virtual_mass=(1, 2),
                             operator_frequency_hz=0.0)
    with pytest.raises(TypeError, match="bogus"):
        recommend_controller("path", "human", virtual_mass=(1, 2), bogus=1)
    with pytest.raises(ValueError, match="operator_band_hz"):
        recommend_controller("path", "human", virtual_mass=(1, 2),
                             operator_band_hz=(3.0, 1.0))


def test_operator_box_is_flagged_and_agrees_with_eigenvalues():
    box = dict(ARM, arm_mass=(0.5, 3.0))
    r = recommend_controller("rcm", "human", force_filter_hz=(2.0, 5.0),
                             n_values=2, force_range=(0.2, 0.2), n_forces=1,
                             min_gain_margin=1.0, full_design=False, **box)
    assert r.design is None and r.feasible == (True, False)
    assert len(r.boundaries) == 1 and 2.0 < r.boundaries[0] < 5.0
    if not r.certified:  # the cone's box sets are sampled: said so
        assert "NOT proved" in r.table() and "NOT proved" in r.note
    else:
        assert "NOT proved" not in r.table()
    from models.params import paper_design

    kw = dict(paper_design("rcm", "human"), force=0.2, **ARM)
    lo, hi = r.kd_pieces[0][0]
    k_mid = 0.5 * (lo + hi)
    # eigenvalues at the box's mass ends: stable inside the found set at 2 Hz
    for m in (0.5, 3.0):
        assert _rho(**dict(kw, arm_mass=m, k_d=k_mid, force_filter_hz=2.0)) < 1
    # at 5 Hz the heavy end is unstable at every k_d of a grid
    assert min(_rho(**dict(kw, arm_mass=3.0, k_d=k, force_filter_hz=5.0))
               for k in np.linspace(0.01, 0.99, 25)) > 1.0


def test_velocity_loop_cost_closed_forms():
    """Path: the velocity loop is the ZOH lag along D, |a_v / (1 - (1 - a_v)
    e^{-j w T})|, a_v = 1 - exp(-2 pi f_v T); over a band the worst ratio is
    at its top (the lag's magnitude falls with frequency).  Cone: the
    turning 2-D lag on the error-direction port at k_d = 0, whose closed
    form (test_passivity.test_cone_velocity_loop_closed_form) with a_v = 1
    is the port without the loop: ratio |Y(a_v)| / |Y(1)|."""
    from models.params import paper_design

    kw = paper_design("path", "human")
    T = kw["servo_period"]
    r = recommend_controller("path", "human", velocity_bandwidth_hz=(5.0, 40.0),
                             n_values=3, full_design=False, operator_band_hz=(0.5, 4.0))
    w = 2 * math.pi * 4.0
    for f, ratio, at in zip(r.values, r.admittance_ratio, r.cost_frequency_hz):
        assert ratio == pytest.approx(lag_magnitude(1 - math.exp(-2 * math.pi * f * T),
                                                    w, T), rel=1e-9)
        assert at == pytest.approx(4.0)
    assert r.cost_direction == "preferred" and "0.5-4 Hz" in r.table()
    kc = paper_design("rcm", "human")
    T, c, ct, fo, d = kc["servo_period"], kc["c"], kc["c_tau"], kc["force"], 1
    assert kc["servo_delay"] == pytest.approx(d * T)
    rc = recommend_controller("rcm", "human", velocity_bandwidth_hz=(5.0, 40.0),
                              n_values=2, full_design=False, k_d=0.08,
                              force_range=(fo, fo), n_forces=1, min_gain_margin=1.0,
                              operator_frequency_hz=2.0)
    assert rc.cost_direction == "normal, k_d = 0" and "not derived" in rc.note
    z = np.exp(1j * 2 * math.pi * 2.0 * T)
    al = c * fo * T
    k0 = (np.exp(1j * al) - 1) / (1j * al)

    def y(av):
        return abs(z ** (-d) * (av * c * ct / 2) * (
            k0 * np.exp(1j * d * al) / (1 - (1 - av) * np.exp(1j * al) / z)
            + np.conj(k0) * np.exp(-1j * d * al) / (1 - (1 - av) * np.exp(-1j * al) / z)))
    for f, ratio in zip(rc.values, rc.admittance_ratio):
        assert ratio == pytest.approx(y(1 - math.exp(-2 * math.pi * f * T)) / y(1.0),
                                      rel=1e-9)


def test_json_and_recommend_kd_delegation():
    """to_dict is JSON (the table's columns); recommend_kd with a controller
    range returns recommend_controller's result for the same call."""
    import json

    from analysis.design import recommend_kd

    kw = dict(n_values=2, full_design=False, force_range=(1.0, 4.0), n_forces=2)
    r = recommend_kd("path", "human", velocity_bandwidth_hz=(5.0, 40.0), **kw)
    ref = recommend_controller("path", "human", velocity_bandwidth_hz=(5.0, 40.0), **kw)
    assert r.variable == "velocity_bandwidth_hz"
    assert r.values == ref.values and r.feasible == ref.feasible
    assert r.admittance_ratio == ref.admittance_ratio
    d = json.loads(json.dumps(r.to_dict()))
    assert d["values"] == list(r.values) and d["unit"] == "Hz"
    assert d["force_factor"] == pytest.approx([1 / x for x in r.admittance_ratio])
    with pytest.raises(TypeError, match="one controller range"):
        recommend_kd("path", "human", virtual_mass=(1, 2), force_filter_hz=(1, 2))


def test_a_design_whose_margins_are_not_proved_is_not_proved(monkeypatch):
    """audit10: recommend_controller's verdict ANDs the flags behind it.  On
    the recommend_kd route (no operator box, k_d not given) it read only the
    scan's stable sets: with every margin of the design NOT proved (here
    marked so: the k_d within its piece's end band,
    analysis.margins.Margins.proved False) it still said PROVED.  The
    _fixed_kd_design route already required each margin's proof."""
    import dataclasses

    import analysis.design.recommend as rec

    real = rec._margins_at

    def unproved(*a, **k):
        m = real(*a, **k)
        return dataclasses.replace(m, checks=dict(m.checks, within_end_tolerance=True))

    monkeypatch.setattr(rec, "_margins_at", unproved)
    r = recommend_controller("path", "perfect", force_filter_hz=(10.0, 30.0), n_values=2,
                             n_forces=2, force_range=(1.0, 4.0))
    assert r.design is not None and r.design.feasible
    assert not any(m.proved for m in r.design.margins)
    assert r.verdict() == "NOT proved" and not r.proved
    assert r.proof["phase_margin_deg"].startswith("NOT proved")
    assert r.to_dict()["proved"] is False


def test_note_says_why_a_box_design_has_no_phase_or_delay_margin():
    # the cone's box designs have no gain crossover at any sampled operator,
    # so their worst operators carry no phase or delay margin: the note said
    # "(phase and delay margins: )" (paper_figs/design/recommend_rcm_human.json
    # regenerated on 8292aba..3898f4e); it names the reason instead
    from analysis.controller_design import _margin_labels_text

    none = _margin_labels_text({"feasibility (stability, gain margin)": "certified",
                                "gain_margin": "certified", "spectral_radius": "sampled"})
    assert none == " (phase and delay margins: none, no sampled operator has a gain crossover)"
    both = _margin_labels_text({"gain_margin": "certified", "phase_margin_deg": "certified",
                                "delay_margin_s": "sampled"})
    assert both == " (phase and delay margins: phase_margin_deg certified, delay_margin_s sampled)"
