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
                                     ("virtual_mass", (2e-3, 2e-2))])
def test_boundary_is_a_crossing_of_the_spectral_radius(var, rng):
    r = recommend_controller("rcm", "human", **{var: rng}, n_values=3,
                             k_d=0.08, force_range=(0.2, 0.2), n_forces=1,
                             min_gain_margin=1.0, full_design=False, **ARM)
    assert len(r.boundaries) == 1
    b = r.boundaries[0]
    from models.params import paper_design

    kw = dict(paper_design("rcm", "human"), k_d=0.08, force=0.2, **ARM)
    inside = b * (1 - 1e-3) if var == "force_filter_hz" else b * (1 + 1e-3)
    outside = b * (1 + 1e-3) if var == "force_filter_hz" else b * (1 - 1e-3)
    assert _rho(**dict(kw, **{var: inside})) < 1.0
    assert _rho(**dict(kw, **{var: outside})) > 1.0
    # the feasible side of the table agrees
    vals = np.array(r.values)
    ok = np.array(r.feasible)
    if var == "force_filter_hz":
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


def test_operator_box_is_flagged_and_agrees_with_eigenvalues():
    box = dict(ARM, arm_mass=(0.5, 3.0))
    r = recommend_controller("rcm", "human", force_filter_hz=(2.0, 5.0),
                             n_values=2, force_range=(0.2, 0.2), n_forces=1,
                             min_gain_margin=1.0, **box)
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
