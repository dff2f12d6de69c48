"""StableSet.proved_piece: a certified set proves its pieces only farther
than its tolerance from their open ends (the audit's tolerance-band finding:
robust_margins, the Z-width label, stable_kd.py and the box design called a
k_d in (hi - tolerance, hi) stable and proved).

References: the definition of ``certified`` in analysis.stability (every
point farther than ``tolerance`` from a piece's ends is proved), on sets
built by hand; the CLI case is the robust set's own end and tolerance.
"""
import json

import numpy as np
import pytest

from analysis.stability import StableSet


def _set(**kw):
    base = dict(parameter="k_d", intervals=((0.0, 0.2), (0.3, 0.5)), method="d-decomposition",
                tolerance=1e-5, closed=((True, False), (False, False)))
    base.update(kw)
    return StableSet(**base)


def test_open_ends_carry_a_band_closed_ends_do_not():
    s = _set()
    assert s.proved_piece(0.1) == (0.0, 0.2)
    assert s.proved_piece(0.0) == (0.0, 0.2)            # closed end: part of the proof
    assert s.piece(0.2 - 5e-6) == (0.0, 0.2)             # inside the set ...
    assert s.proved_piece(0.2 - 5e-6) is None            # ... but not proved
    assert s.proved_piece(0.2 - 2e-5) == (0.0, 0.2)
    assert s.proved_piece(0.3 + 5e-6) is None            # open lower end
    assert s.proved_piece(0.3 + 2e-5) == (0.3, 0.5)
    assert s.proved_piece(0.25) is None and s.piece(0.25) is None


def test_uncertified_sets_prove_nothing_and_other_parameters_scale_the_band():
    assert _set(certified=False).proved_piece(0.1) is None
    f = _set(parameter="force", intervals=((0.0, 100.0),), closed=((False, False),),
             tolerance=1e-6, bounds=(0.0, 1000.0))
    assert f.proved_piece(100.0 - 5e-5) is None          # band 1e-6 * 100
    assert f.proved_piece(100.0 - 2e-4) == (0.0, 100.0)


def test_enumerations_are_exact():
    s = StableSet(parameter="servo_delay", intervals=((0.01, 0.02),), method="enumeration",
                  tolerance=0.0, bounds=(0.0, 0.05))
    assert s.proved_piece(0.02) == (0.01, 0.02)


def test_stable_kd_cli_says_not_proved_inside_the_band(capsys):
    # path/human, tick-rate camera, arm mass 0.5-1 kg (the audit's case)
    from _programs import program
    from tests.test_robust import TICK, _point

    s = _point(arm_mass=(0.5, 1.0))
    assert s.certified
    (lo, hi), = s.intervals
    main = program("stable_kd.py").main
    args = ["--task", "path", "--user", "human", "--sensor-period", str(TICK["sensor_period"]),
            "--sensor-latency", str(TICK["sensor_latency"]), "--arm-mass", "0.5:1.0"]
    assert main(args + ["--k-d", repr(hi - 0.5 * s.tolerance), "--json"]) == 0
    band = json.loads(capsys.readouterr().out)["design"]
    assert band["stable"] is True and band["proved"] is False
    assert main(args + ["--k-d", repr(hi - 0.5 * s.tolerance)]) == 0
    assert "NOT proved stable" in capsys.readouterr().out
    assert main(args + ["--k-d", repr(hi - 4 * s.tolerance), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["design"]["proved"] is True


def test_z_width_label_in_and_out_of_the_band():
    # the Z-width box label: within the band "NOT proved", further in "certified"
    from types import SimpleNamespace

    from analysis.zwidth import z_width_box
    from tests.test_robust import TICK, _point

    arm = dict(arm_damping=6.45, arm_stiffness=135.0)
    s = _point(arm_mass=(0.5, 1.0), **arm)
    (lo, hi), = s.intervals

    def label(k_d):
        res = SimpleNamespace(task="path", user="human", k_d=k_d, arm_damping=6.45,
                              parameters=dict(TICK, k_d=k_d, arm_stiffness=135.0))
        return z_width_box(res, box=dict(arm_mass=(0.5, 1.0)))

    band, inside = label(hi - 0.5 * s.tolerance), label(hi - 4 * s.tolerance)
    assert band["stable_set"].intervals == s.intervals
    assert band["stable"] and not band["certified"] and "NOT proved" in band["label"]
    assert inside["stable"] and inside["certified"] and "NOT" not in inside["label"]


def test_box_design_is_not_proved_inside_the_band(monkeypatch):
    # robust_recommend_kd's PROVED flag (c9fd25a): a design k_d within a
    # certified robust set's tolerance of its open end is NOT proved.  The
    # fastest-convergence search never lands there on its own (the settling
    # radius tends to 1 at the end), so it is made to take the top of the
    # gain-margin piece, with a gain margin of 1 + 1e-12 (in the band) and of
    # 1.001 (g 0.1 % inside: 1e-4 in k_d, far outside a band of <= 1e-5).
    # Reference: the robust set's own end and tolerance (the definition of
    # certified).
    import analysis.boxdesign as bd
    from tests.test_robust import TICK

    def top(task, user, kw, forces, lo, hi, rho=None):
        return hi, float(np.max((rho or bd._rho)(task, user, kw, forces, np.array([hi]))))

    monkeypatch.setattr(bd, "_minimise_rho", top)
    kw = dict(**TICK, arm_mass=(0.5, 1.0), n_forces=2, force_range=(2.0, 2.0),
              min_phase_margin_deg=None)
    band = bd.robust_recommend_kd("path", "human", min_gain_margin=1.0 + 1e-12, **kw)
    s = band.stable_sets[0]
    assert s.certified and band.feasible
    (lo, hi), = s.intervals
    assert 0.0 < hi - band.k_d <= s.tolerance
    assert not band.proved and "tolerance of its end" in band.reason
    inside = bd.robust_recommend_kd("path", "human", min_gain_margin=1.001, **kw)
    assert hi - inside.k_d > 4 * s.tolerance
    assert inside.proved and "tolerance" not in inside.reason
