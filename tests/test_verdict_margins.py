"""Verdicts within rounding of the unit circle, and the guards audit9 added.

References are independent of the code under test: 50-digit mpmath roots of
the closed-form characteristic polynomial evaluated from the same double
inputs (``symbolic/DERIVATION.md`` section 9: the cone with the perfect user
at one sample per tick and servo delay ``d`` ticks has ``p(z) = z^d (z - 1)
+ T a kappa(d)``, ``T a = T s F c k_d (1 - c_tau) / (1 - k_d)``, ``kappa(d)
= 2 sin(x/2) cos(d x + x/2) / x``, ``x = F T c``).
"""

from __future__ import annotations

import mpmath
import pytest

from analysis.stability import stable_intervals
from models.params import SERVO_PERIOD, paper_design

T = SERVO_PERIOD

#: k_d five ulps above the cone's (perfect user, paper design) stable end at
#: a servo delay of 10 ticks (0.9781971456314354): its loop's radius is
#: 1 + 1.6e-15 (50 digits), numpy.linalg.eigvals says 1 - 4.4e-16.
KD_EDGE = float.fromhex("0x1.f4d6419b0e1d4p-1")


def _exact_radius(d, delay):
    """Largest root modulus of z^delay (z - 1) + T a kappa(delay), 50 digits."""
    mpmath.mp.dps = 50
    T_, c, ct, F, s, kd = (mpmath.mpf(float(d[k])) for k in
                           ("servo_period", "c", "c_tau", "force", "error_scale", "k_d"))
    x = F * T_ * c
    kap = 2 * mpmath.sin(x / 2) * mpmath.cos(delay * x + x / 2) / x
    g = T_ * s * F * c * kd * (1 - ct) / (1 - kd) * kap
    coef = [mpmath.mpf(1), mpmath.mpf(-1)] + [mpmath.mpf(0)] * (delay - 1) + [g]
    return max(abs(r) for r in mpmath.polyroots(coef, maxsteps=200, extraprec=200))


def test_enumerated_delay_within_rounding_of_the_circle_is_not_certified():
    # audit9: the enumeration decided each delay by eigvals' rho < 1 with no
    # margin and certified the set: here {0..10 ticks}, while the loop at 10
    # ticks has rho = 1 + 1.6e-15 (unstable) in 50-digit arithmetic
    d = dict(paper_design("rcm", "perfect"), k_d=KD_EDGE)
    assert _exact_radius(d, 10) - 1 > 1e-15
    assert 1 - _exact_radius(d, 9) > 1e-3
    d.pop("servo_delay")
    s = stable_intervals("servo_delay", "rcm", "perfect", bounds=(0.0, 11 * T), **d)
    assert not s.certified and s.to_dict()["certified"] is False
    assert "NOT certified" in s.describe() and "servo_delay = 0.0333333 s" in s.note
    assert s.proved_piece(10 * T) is None
    # the other delays keep proved verdicts (9 ticks stable, 11 unstable)
    assert s.stable[9] and not s.stable[11]


def test_enumeration_of_a_clear_design_stays_certified():
    # the paper's cone at k_d = 0.5: every delay's radius far from 1; k_d = 0
    # is the exact root at z = 1 (proved unstable, no margin needed)
    s = stable_intervals("servo_delay", "rcm", "perfect", k_d=0.5, bounds=(0.0, 6 * T))
    assert s.certified and s.stable == (True,) * 7 and s.note == ""
    s0 = stable_intervals("servo_delay", "path", "perfect", k_d=0.0, bounds=(0.0, 3 * T))
    assert s0.certified and not any(s0.stable)


def test_delay_axis_boundary_is_not_certified_when_any_column_is_not():
    # audit9: the map's boundary method carried the LAST column's flag only
    from analysis.gainmap import gain_map

    m = gain_map("rcm", "perfect", x=("k_d", KD_EDGE, 0.99, 2),
                 y=("servo_delay", 0.0, 11 * T, 12))
    assert "NOT certified at 1 of 2 x values" in m.boundary_method


#: audit6's delay-10 design on the cone: F = 601.39... N m, c = 5 - 19 ulp,
#: servo delay 10 ticks: the exact kappa(10) = -9.56e-17 (computed +3.8e-15)
F10, C10 = float.fromhex("0x1.2cb1fef954415p+9"), float.fromhex("0x1.3ffffffffffebp+2")


def _kappa(F, c, age):
    mpmath.mp.dps = 50
    x = mpmath.mpf(F) * mpmath.mpf(T) * mpmath.mpf(c)
    return 2 * mpmath.sin(x / 2) * mpmath.cos(age * x + x / 2) / x


def test_fixture_mimo_set_of_a_fast_turning_cone_fixture_is_not_certified():
    # audit9: fixture_mimo_stable_kd_intervals had no rotation check; on the
    # cone fixture at the delay-10 design (exact T a kappa(10) < 0 for every
    # k_d > 0: unstable) it certified (0, 0.99999999998)
    from analysis.mimo import fixture_mimo_stable_kd_intervals
    from models.fixtures.registry import as_task

    assert _kappa(F10, C10, 10) < 0
    d = dict(c=C10, c_tau=0.0, force=F10, error_scale=1e3, servo_period=T,
             servo_delay=10 * T, sensor_period=T, sensor_latency=0.0)
    s = fixture_mimo_stable_kd_intervals(as_task("cone"), "perfect", **d)
    assert s.intervals and not s.certified and "rotation factors" in s.note
    assert s.to_dict()["certified"] is False and "NOT certified" in s.describe()


def test_tick_family_refuses_a_fast_turning_cone_fixture():
    # audit9: robust_ctrl's tick family checked the built-in cone only
    # (_rotation_rel without fixtures=True); at F = 600 N m, c = 5, 10 ticks
    # the built-in cone is refused (relative 2.2e-12 > 1e-13) while the cone
    # fixture's family was built; now both are refused
    from analysis.robust_bnb import NoFamily, family

    d = dict(c=5.0, c_tau=0.0, force=600.0, error_scale=1e3, servo_period=T,
             servo_delay=10 * T, sensor_period=T, sensor_latency=0.0,
             force_filter_hz=10.0, human_delay=0.0, human_gain=0.1)
    for task in ("rcm", "cone"):
        with pytest.raises(NoFamily, match="rotation factors"):
            family(task, "human", d, ("human_gain",), {"human_gain": (0.1, 0.3)})


def test_coupled_fixture_rotation_estimate_is_wired():
    # audit9: for m > 1 (the helix tube: per-tick matrices turned by the
    # frame since the sample) _rotation_rel(fixtures=True) gave 0; now the
    # estimate of symbolic.plant_inputs._coupled_rotation_rel: on the paper
    # tube ~5e-15 (of the order of the scalar fixtures' 4.5e-15), far below
    # the sets' 1e-10, so the paper tube's set stays certified
    from analysis.stability import stable_kd_intervals
    from models.fixtures.registry import as_task
    from symbolic.plant_inputs import _rotation_rel

    fx = as_task("tube")
    d = paper_design(fx, "perfect")
    rel = _rotation_rel(fx, "perfect", d, fixtures=True)
    assert 1e-15 < rel < 1e-13
    assert _rotation_rel(fx, "perfect", dict(d, transport=False), fixtures=True) == 0.0
    d.pop("k_d")
    assert stable_kd_intervals(fx, "perfect", **d).certified


def test_rounding_status_says_what_each_certificate_rests_on():
    # audit9: robust_ctrl's tick family estimates its rounding (two
    # evaluations), the D-decomposition's crossings and sides are
    # floating-point eigenvalues; both read "certified" like the bounded
    # certificates.  Now StableSet.rounding, to_dict and describe say which
    from analysis.stability import stable_kd_intervals

    kw = dict(sensor_period=T, sensor_latency=0.0, servo_delay=0.0, human_delay=0.0,
              human_gain=0.0)
    tick = stable_kd_intervals("path", "human", arm_mass=(0.05, 1.5), force_filter_hz=10.0,
                               **kw)
    assert tick.certified and tick.method == "branch and bound"
    # audit13: the tick family's evaluation is bounded now, for the tick
    # matrices as computed (their construction is not covered)
    assert tick.rounding == "computed" and tick.to_dict()["rounding"] == "computed"
    assert "evaluation rounding bounded for the tick or closed-loop matrices as computed" \
        in tick.describe()
    assert "construction not covered" in tick.describe()
    assert "verified determinants" in tick.note and "not for their" in tick.note
    assert "estimated" not in tick.note and "estimated" not in tick.describe()
    closed = stable_kd_intervals("path", "human", sensor_period=10 * T,
                                 human_gain=(100.0, 300.0))
    assert closed.certified and closed.method == "branch and bound"
    assert closed.rounding == "bounded" and "not bounded" not in closed.describe()
    point = stable_kd_intervals("rcm", "perfect")
    assert point.certified and point.rounding == "eigenvalues"
    assert "eigenvalues estimated, not bounded" in point.describe()
    scan = stable_intervals("force", "rcm", "perfect", k_d=0.5)
    assert scan.certified and scan.rounding == "bounded"


def test_stable_kd_cli_prints_the_rounding_status(capsys):
    import json

    from scripts.stable_kd import main

    assert main(["--task", "rcm", "--user", "perfect"]) == 0
    assert "rounding: eigenvalues (estimated, not bounded)" in capsys.readouterr().out
    assert main(["--task", "rcm", "--user", "perfect", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rounding"] == "eigenvalues"


def _lmi_design():
    return dict(c=C10, error_scale=1e9, servo_period=T, servo_delay=10 * T,
                sensor_period=T, sensor_latency=0.0)


def test_tick_lmi_over_a_rounding_narrow_box_is_not_a_crash():
    # audit7/audit9: at the delay-10 design with error_scale 1e9 and c_tau in
    # [0, 1e-9] the tick model's Bernstein fit took degree 0 in c_tau (its
    # effect 2.3e-12 of the matrices, below the fit's 1e-9) and then failed
    # the rounding-level check: RuntimeError "phase 0 is not polynomial",
    # which aborted certified_kd_max's bisection at k_d 0.87
    from analysis.lmi import certified_kd_max
    from analysis.tick_model import tick_family

    box = {"c_tau": (0.0, 1e-9)}
    fam = tick_family("rcm", "perfect", k_d=0.87, box=box, force=F10, **_lmi_design())
    assert fam.phases[0].shape[0] == 2  # degree 1 in c_tau: its two ends
    m = certified_kd_max("rcm", "perfect", box=box, time_variation="tick", force=F10,
                         k_d_range=(0.7, 0.95), n_scan=2, k_d_tol=0.1, **_lmi_design())
    assert m.k_d_max is None and "rotation factors" in m.note


def test_frame_lmi_over_a_few_ulps_force_box_says_why():
    # audit7/audit9: a force box 4 ulps wide at the same design raised a bare
    # RuntimeError from the Bernstein fit (its matrices' variation is their
    # rounding); now a ValueError naming the argument, its range and what
    # is allowed, and certified_kd_max reports NOT certified steps
    import math

    from analysis.lmi import certified_kd_max, certify_box

    box = {"force": (F10, F10 + 4 * math.ulp(F10))}
    with pytest.raises(ValueError, match=r"force in \[601\.39059368719\d*, .*allowed: "):
        certify_box("rcm", "perfect", k_d=0.5, box=box, time_variation="frame", c_tau=0.0,
                    **_lmi_design())
    m = certified_kd_max("rcm", "perfect", box=box, time_variation="frame", c_tau=0.0,
                         k_d_range=(0.0, 0.9), n_scan=2, k_d_tol=0.4, **_lmi_design())
    assert m.k_d_max is None and "not approximated" in m.note
    assert all(status == "unverified" for _, status in m.steps)


def _exact_q_range(dlo, dhi, alo, ahi):
    """Range of sin(D + a) - sin(D) on the rectangle (the doubles as exact
    reals), 50 digits: corners, and the stationary points of the edges and
    the inside with mpmath's pi (the closed form of the extremes)."""
    mpmath.mp.dps = 50
    D0, D1, A0, A1 = (mpmath.mpf(x) for x in (dlo, dhi, alo, ahi))
    pi = mpmath.pi
    pts = [(d, a) for d in (D0, D1) for a in (A0, A1)]
    for d in (D0, D1):
        j0 = int(mpmath.floor((d + A0 - pi / 2) / pi))
        pts += [(d, pi / 2 + j * pi - d) for j in range(j0 - 1, j0 + int(A1 / pi) + 3)]
    for a in (A0, A1):
        j0 = int(mpmath.floor((D0 + a / 2) / pi))
        pts += [(j * pi - a / 2, a) for j in range(j0 - 1, j0 + int((D1 - D0) / pi) + 3)]
    for m in range(int(A0 / pi), int(A1 / pi) + 2):
        for j in range(int((D0 - pi / 2) / pi) - 1, int((D1 - pi / 2) / pi) + 2):
            pts.append((pi / 2 + j * pi, m * pi))
    v = [mpmath.sin(d + a) - mpmath.sin(d) for d, a in pts
         if D0 <= d <= D1 and A0 <= a <= A1]
    return min(v), max(v)


def test_tick_model_rotation_ranges_enclose_the_exact_ranges():
    # audit7 "not done", audit9: sin_difference_range's extremes are float
    # evaluations at float candidates; on these rectangles the computed
    # range misses the exact one (by up to ~1e-14), so the tick model's
    # vertices did not enclose every tick matrix.  The tick family's ranges
    # are now widened by a bound of that rounding
    import math
    import random

    from analysis.tick_model import _widened_ranges, sin_difference_range

    rng = random.Random(5)
    missed = 0
    for _ in range(40):
        a0 = 10 ** rng.uniform(-4, 1)
        a1 = a0 * (1 + 10 ** rng.uniform(-12, 0))
        A = rng.choice([1, 3, 10, 100])
        d0, d1 = A * a0, A * a1
        if rng.random() < 0.3:  # a stationary point just inside an edge
            d0 = math.pi / 2 * rng.choice([1, 3, 5]) - a1 + rng.uniform(-1e-12, 1e-12)
            d1 = d0 + 1e-3
        lo, hi = sin_difference_range(d0, d1, a0, a1)
        elo, ehi = _exact_q_range(d0, d1, a0, a1)
        missed += lo > elo or hi < ehi
        (wlo, whi), _ = _widened_ranges(d0, d1, a0, a1)
        assert wlo <= elo and ehi <= whi
        assert whi - ehi < 1e-12 and elo - wlo < 1e-12  # no wider than rounding
    assert missed > 10


def test_tick_family_rotation_range_encloses_the_exact_turns():
    # the cone's force box 0.1-0.4 N m at the paper's c and T: q_m over the
    # exact turns A c F T (the products of the doubles, 50 digits)
    from analysis.tick_model import tick_family

    fam = tick_family("rcm", "perfect", k_d=0.5, box={"force": (0.1, 0.4)})
    ((name, lo, hi),) = fam.tick_parameters[0]
    mpmath.mp.dps = 50
    c, T_ = mpmath.mpf(5.0), mpmath.mpf(fam.dt)
    a0, a1 = c * mpmath.mpf(0.1) * T_, c * mpmath.mpf(0.4) * T_
    A = fam.structure.servo_delay_ticks
    # q = sin(D + a) - sin(D), D in [A a0, A a1], a in [a0, a1]: increasing in
    # a and decreasing in D here (D + a < pi/2), so the ends are exact
    e_lo = mpmath.sin(A * a1 + a0) - mpmath.sin(A * a1)
    e_hi = mpmath.sin(A * a0 + a1) - mpmath.sin(A * a0)
    assert name == "q_m" and lo <= e_lo and e_hi <= hi
    assert e_lo - lo < 1e-15 and hi - e_hi < 1e-15


if __name__ == "__main__":  # pragma: no cover
    pytest.main([__file__, "-q"])


#: A short k_d piece whose test point is within rounding of rho = 1 (audit11):
#: the cone, perfect user, 9 ticks of servo delay, F = 210.726... N m, where
#: kappa(9) = -0.2067 (every k_d > 0 is unstable), scanned on (0, KD_SHORT).
F_SHORT, KD_SHORT = 210.72617974173937, 2.7999099900700374e-16


def test_d_decomposition_test_point_within_rounding_is_not_certified():
    # main 44e0d35 claimed the piece (0, 2.8e-16), certified: the D-decomposition
    # decided it by eigvals' rho < 1 at its mid point (0.9999999999999996),
    # while the loop there has rho = 1 + 1.0e-16 in 50-digit arithmetic
    d = dict(paper_design("rcm", "perfect"), force=F_SHORT, servo_delay=9 * T,
             k_d=0.5 * KD_SHORT)
    assert _exact_radius(d, 9) - 1 > 5e-17
    d.pop("k_d")
    with pytest.warns(UserWarning, match="test point"):
        s = stable_intervals("k_d", "rcm", "perfect", bounds=(0.0, KD_SHORT), **d)
    assert s.method == "d-decomposition"
    assert not s.certified and s.to_dict()["certified"] is False
    assert "NOT certified" in s.describe()
    assert "test point k_d = 1.3999549950350187e-16" in s.to_dict()["note"]
    assert s.rounding == "eigenvalues"
    assert all(s.proved_piece(x) is None for x in (0.25 * KD_SHORT, 0.5 * KD_SHORT))


def test_d_decomposition_clear_pieces_stay_certified():
    # the paper's cone and path (perfect user): every test point proved; the
    # k_d = 0 end is the exact root at z = 1 (open); closed forms of the ends:
    # the 1-tick cone g = 300 / kappa (stable_kd_intervals' docstring)
    from analysis.stability import stable_kd_intervals

    s = stable_kd_intervals("rcm", "perfect")
    assert s.certified and s.closed == ((False, False),)
    assert "each piece's test point proved" in s.note


def test_coupled_unit_loop_nonlinear_error_names_the_arguments():
    # audit9 'noticed': the helix tube a whole turn a tick (x = c F T
    # sigma_rate = 2 pi (1 + 1e-5)) fails the linearity check in g; the error
    # named only the fixture, now the arguments, their values and the range
    import math

    from symbolic.fixture_derive import local_sigma_rate
    from models.fixtures.registry import as_task
    from analysis.stability import stable_kd_intervals

    rate = float(local_sigma_rate(as_task("tube")))
    force = 2 * math.pi * (1 + 1e-5) / (5.0 * T * rate)
    with pytest.raises(ValueError, match=(
            r"not linear in g.*relative departure [0-9.e-]+, allowed <= 1e-12\) at "
            rf"c=5\.0, force={force!r}, servo_period={T!r}; the frame turns by "
            r"c F T sigma_rate = 6\.28324\d* rad a tick \(1\.00001 turns\); allowed: ")):
        stable_kd_intervals("tube", "perfect", c=5.0, force=force)


def test_lmi_rotation_guard_covers_the_cone_fixture():
    # audit9 'noticed': lmi.box._rotation_note checked only task == "rcm"; the
    # cone FIXTURE's vertex matrices at audit6's delay-10 design (exact
    # kappa(10) = -9.56e-17, computed +3.8e-15) were not rotation-checked
    from analysis.lmi import certify_box

    F = float.fromhex("0x1.2cb1fef954415p+9")
    c = float.fromhex("0x1.3ffffffffffebp+2")
    r = certify_box("cone", "perfect", k_d=0.5, box={"c_tau": (0.0, 1e-9)},
                    time_variation="frame", force=F, c=c, servo_delay=10 * T,
                    error_scale=1e10)
    assert r.status != "certified"
    assert "NOT certified: the rotation factors of fixture" in r.note
    assert "an estimate for a fixture" in r.note
    # the paper's cone fixture: no note (relative rounding ~4.5e-15 < 16 n eps)
    from analysis.lmi.box import _design_keywords, _rotation_note

    kw = _design_keywords("cone", "perfect", {})
    assert _rotation_note("cone", "perfect", {"c_tau": (0.0, 0.5)}, kw, 3) == ""


def test_edge_theorem_takes_the_matrix_certificate_of_its_test_points(monkeypatch):
    # audit11: the Edge Theorem's vertex pieces and the reference vertex at
    # each piece's ends were decided by rho < 1 as computed; they now need the
    # power/Stein certificate (analysis.matrix_verdict).  Wiring: with that
    # certificate proving nothing, the set must say NOT certified and why
    # (no natural Edge-Theorem case within rounding of 1 was constructed)
    import numpy as np

    import analysis.matrix_verdict as mv
    from analysis.robust import robust_stable_kd

    box = dict(human_gain=(1.0, 2.0), human_delay=(0.0, 0.0))
    s = robust_stable_kd("rcm", "human", **box)
    assert s.method.startswith("edge theorem") and s.certified
    monkeypatch.setattr(mv, "matrix_verdicts", lambda A, eta=mv.MATRIX_ETA: (
        np.max(np.abs(np.linalg.eigvals(A)), axis=-1) < 1, np.zeros(np.shape(A)[:-2], bool)))
    s2 = robust_stable_kd("rcm", "human", **box)
    assert s2.intervals == s.intervals
    assert not s2.certified and s2.to_dict()["certified"] is False
    assert s2.note.startswith("NOT certified: the Edge Theorem's vertex verdict at k_d = ")
    assert "NOT certified" in s2.describe()


def test_loop_sets_pieces_take_the_matrix_certificate(monkeypatch):
    # audit11: loop_gain_intervals decided a piece by rho + 1e-10 < 1 and a
    # spread estimate; its test points now need the power/Stein certificate.
    # Wiring: with the certificate proving nothing the set is NOT certified
    # and says why; the Jury closed form 0 < k < 2 of 0.5/(z^2 - z) stays
    import numpy as np

    import analysis.matrix_verdict as mv
    from analysis.loop_sets import loop_gain_intervals

    import control

    L = control.tf([0.5], [1.0, -1.0, 0.0], 1.0)
    s = loop_gain_intervals(L)
    assert s.certified and len(s.intervals) == 1
    assert abs(s.intervals[0][1] - 2.0) < 1e-12
    monkeypatch.setattr(mv, "matrix_verdicts", lambda A, eta=mv.MATRIX_ETA: (
        np.max(np.abs(np.linalg.eigvals(A)), axis=-1) < 1, np.zeros(np.shape(A)[:-2], bool)))
    s2 = loop_gain_intervals(L)
    assert s2.intervals == s.intervals and not s2.certified
    assert "is not proved below one (no power/Stein certificate" in s2.note


def test_first_few_names_five_points_and_counts_the_rest():
    """The notes' listing of unproved points (analysis._common._first_few)."""
    from analysis._common import _first_few

    assert _first_few([], str) == ""
    assert _first_few([1, 2], lambda x: f"x={x}") == "x=1, x=2"
    assert _first_few(list(range(7)), str) == "0, 1, 2, 3, 4 and 2 more"
    assert _first_few(list(range(5)), str) == "0, 1, 2, 3, 4"


def test_a_rotation_check_that_raises_leaves_the_set_not_certified(monkeypatch):
    """The rotation guard (analysis.stability.intervals._with_rotation_check)
    returned the set unchanged, certified, when its own check raised; nothing
    then bounds the factors' rounding, so the set is NOT certified, saying why."""
    import analysis.stability.intervals as iv
    from analysis.stability import stable_kd_intervals

    assert stable_kd_intervals("rcm", "perfect").certified

    def boom(*a, **k):
        raise ValueError("no factors here")

    monkeypatch.setattr(iv, "_rotation_rel_at", boom)
    s = stable_kd_intervals("rcm", "perfect")
    assert not s.certified and s.intervals
    assert "could not be bounded" in s.note and "no factors here" in s.note
    assert s.to_dict()["certified"] is False and "NOT certified" in s.describe()
