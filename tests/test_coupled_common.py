"""Common-perturbation margins of coupled m x m loops (analysis/mimo_common.py)
and their use in a coupled fixture's margins and the gate (audit3, issue 14).

References: the closed form of two integrators coupled by a rotation,
``L = g R(phi) / (z - 1)`` (closed-loop roots ``1 - g e^{+-j (phi - theta)}``
with every channel rotated by ``e^{-j theta}``), and the eigenvalues of the
complex closed loop ``A - e^{-j theta} B C`` (numpy, independent of the
reduced eigenvalue problem the margin comes from).
"""

import json
import math
import warnings

import numpy as np
import pytest

from analysis import margins
from analysis.coupled import unit_loop
from analysis.gate import Requirements, check_design
from analysis.mimo_common import common_phase_margin
from analysis.stability import StabilityWarning
from models.fixtures import Helix
from models.params import paper_design


def _rotation_loop(g, phi):
    R = g * np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    return (np.eye(2), R, np.eye(2), np.zeros((2, 2)), 1.0)


@pytest.mark.parametrize("g, phi_deg", [(0.05, 30.0), (0.05, 60.0), (1.0, 17.0), (0.5, 0.0)])
def test_common_phase_and_delay_margin_closed_form(g, phi_deg):
    phi = math.radians(phi_deg)
    cm = common_phase_margin(_rotation_loop(g, phi))
    assert cm.certified and "independent perturbations" in cm.note
    # |1 - g e^{j psi}| = 1 at cos psi = g/2: theta = acos(g/2) - phi
    assert cm.phase_margin_deg == pytest.approx(math.degrees(math.acos(g / 2) - phi),
                                                abs=1e-9)
    # the loci g e^{+-j phi}/(z - 1) cross |L| = 1 at w = 2 asin(g/2); the
    # common delay (samples) is the lag to -1 over w, the smaller of the two
    w = 2 * math.asin(g / 2)
    lags = [np.mod(np.angle(-g * np.exp(s * 1j * phi) / (np.exp(1j * w) - 1)), 2 * math.pi) / w
            for s in (1, -1)]
    assert cm.delay_margin_s == pytest.approx(min(lags), rel=1e-9)
    assert cm.frequency == pytest.approx(w, rel=1e-9)


def test_unstable_loop_has_no_common_margin():
    cm = common_phase_margin(_rotation_loop(2.5, 0.0))  # root 1 - 2.5 = -1.5
    assert cm.phase_margin_deg is None and not cm.certified and "UNSTABLE" in cm.note


@pytest.fixture(scope="module")
def tube_perfect():
    fx = Helix()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        return fx, margins(fx, "perfect", python_control=False)


def test_tube_phase_margin_is_the_common_one_against_eigenvalues(tube_perfect):
    # audit3: the tube's loop-at-a-time phase margin (80.77 deg) was reported;
    # every channel rotated together by 67.4 deg destabilises it
    fx, m = tube_perfect
    lat = min(m.checks["loop_at_a_time_phase_margins_deg"])
    assert lat == pytest.approx(80.774, abs=1e-3)
    assert m.phase_margin_deg == pytest.approx(67.3624432, abs=1e-6)
    assert m.phase_margin_deg < lat
    assert m.checks["phase_margin_from"].startswith("all channels rotated together")
    d = paper_design(fx, "perfect")
    kd = d.pop("k_d")
    A, B, C, _, _ = unit_loop(fx, "perfect", d)
    G = kd / (1 - kd) * B @ C

    def rho(theta_deg):
        return np.max(np.abs(np.linalg.eigvals(A - np.exp(-1j * np.radians(theta_deg)) * G)))
    pm = m.phase_margin_deg
    assert rho(pm - 1e-6) < 1 < rho(pm + 1e-6)
    assert all(rho(t) < 1 for t in np.linspace(0, pm - 1e-3, 40))
    assert m.disk_phase_margin_deg < pm  # the disk margin covers more perturbations


def test_gate_fails_a_phase_requirement_a_common_rotation_violates(tube_perfect):
    # 70 deg: the loop-at-a-time figure (80.77) passed it before
    c = check_design(dict(fixture="tube", user="perfect"),
                     Requirements(None, 70.0, None))
    assert not c.passed and any("phase margin 67.4 deg < 70 deg" in f for f in c.failures)
    assert check_design(dict(fixture="tube", user="perfect"),
                        Requirements(None, 65.0, None)).passed


def test_limitation_is_said_in_json_and_printout(tube_perfect, capsys):
    from tests._programs import program

    _, m = tube_perfect
    note = m.to_dict()["checks"]["coupled_margins_note"]
    assert "independent simultaneous perturbations" in note and "disk margin" in note
    prog = program("margins.py")
    assert prog.main(["--task", "tube", "--user", "perfect", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "independent simultaneous" in out["checks"]["coupled_margins_note"]
    assert out["phase_margin_deg"] == pytest.approx(67.3624432, abs=1e-6)
    assert prog.main(["--task", "tube", "--user", "perfect"]) == 0
    text = capsys.readouterr().out
    assert "all channels rotated together 67.36 deg" in text
    assert "independent simultaneous perturbations" in text


def test_gate_does_not_pass_on_an_uncertified_common_margin(monkeypatch):
    # a common-rotation margin that is NOT certified may have missed a
    # crossing below it: a phase requirement is not proved by it
    import dataclasses

    import analysis.mimo_common as mc

    real = mc.common_phase_margin

    def uncertified(L):
        return dataclasses.replace(real(L), certified=False, note="NOT certified (test)")
    monkeypatch.setattr(mc, "common_phase_margin", uncertified)
    c = check_design(dict(fixture="tube", user="perfect"), Requirements(None, 45.0, None))
    assert not c.passed and any("common rotation's margin is NOT certified" in f
                                for f in c.failures)
