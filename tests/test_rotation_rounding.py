"""The cone's rotation factors' own rounding in the coefficient bounds
(audit6).  ``kappa(A) = 2 sin(x/2) cos(A x + x/2) / x`` with the turn per
tick ``x = F T c`` is evaluated from the parameters with an absolute
rounding of about ``eps A |x|``; where the turn is large and ``cos`` is near
zero no relative bound covers it.  The closed forms' bounds took the
factors as exact, so a coefficient ``T a kappa`` near zero could have the
wrong sign under a bound of a few eps of itself: the map proved such a
cell stable (by the count; with a larger gain by the Stein certificate of
``plant_arrays``' matrix, which carries the same factor).

References: the coefficients in 50-digit mpmath from the same double
inputs (the tick-rate perfect loop ``z^(d+1) - z^d + T a kappa(d)``, ``T a
= T s F c k_d (1 - c_tau) / (1 - k_d)``; with the human at ``L = d_h = 0``
the last coefficient ``(T a + T K_h c c_tau) kappa(d)``), and the sign of
``p(1)`` (``p(1) < 0`` with ``p -> +inf``: a real root above 1, unstable).
"""

import mpmath
import numpy as np
import pytest

from analysis import robust_family
from analysis.spectral import _spectral_radius
from models.params import paper_design
from symbolic.plants import _structure_coefficients

T = 1 / 300
#: doubles where the exact kappa(100) is negative and the computed one positive
F_ADV = float.fromhex("0x1.2b9fa03252fa6p+9")   # 599.247... N m
C_ADV = float.fromhex("0x1.400000000000bp+2")   # 5 + 11 ulp
#: the same at a servo delay of 10 ticks
F10, C10 = float.fromhex("0x1.2cb1fef954415p+9"), float.fromhex("0x1.3ffffffffffebp+2")


def _exact_last(d, delay):
    """The last coefficient of the tick-rate loop with L = d_h = 0, 50 digits."""
    mpmath.mp.dps = 50
    T_, c, ct, F, s, kd = (mpmath.mpf(float(d[k])) for k in
                           ("servo_period", "c", "c_tau", "force", "error_scale", "k_d"))
    hg = mpmath.mpf(float(d.get("human_gain", 0.0)))
    x = F * T_ * c
    kap = 2 * mpmath.sin(x / 2) * mpmath.cos(delay * x + x / 2) / x
    return (T_ * s * F * c * kd * (1 - ct) / (1 - kd) + T_ * hg * c * ct) * kap


def _adversarial(scale):
    return dict(c=C_ADV, c_tau=0.0, k_d=0.5, force=F_ADV, error_scale=scale, servo_period=T,
                servo_delay=100 * T, sensor_period=T, sensor_latency=0.0)


@pytest.mark.parametrize("scale", [1e3, 1e9])
def test_fast_turning_cone_with_a_wrong_signed_gain_is_not_proved_stable(scale):
    d = _adversarial(scale)
    exact = _exact_last(d, 100)
    assert exact < 0  # p(1) = exact < 0: a real root above 1, the loop is unstable
    coef, rel = _structure_coefficients("rcm", "perfect", bound=True, **d)
    assert coef[-1] > 0  # the double evaluation has the wrong sign ...
    err = abs(mpmath.mpf(float(coef[-1])) - exact)
    assert err <= rel[-1] * abs(coef[-1])  # ... within its bound
    _, _, _, _, v = _spectral_radius("rcm", "perfect", method="auto", verdict=True, **d)
    assert not (bool(v.stable) and bool(v.proved))  # never a proved "stable"


def test_rotation_rounding_is_in_the_robust_family_bound():
    # the human loop at L = d_h = 0: T a and T h share kappa(d), here ~2e-16
    d = paper_design("rcm", "human")
    delay = 20
    d.update(servo_delay=delay * T, sensor_period=T, sensor_latency=0.0, human_delay=0.0,
             k_d=0.3)
    mpmath.mp.dps = 50
    k = int(10 * (delay + 0.5) / np.pi)
    x0 = mpmath.pi * (k + mpmath.mpf(1) / 2) / (delay + mpmath.mpf(1) / 2)
    d["force"] = float(x0 / (mpmath.mpf(d["c"]) * mpmath.mpf(T)))
    ops = {"human_gain": np.array([d["human_gain"]])}
    coef, err, _ = robust_family._coefficients("rcm", "human", d, ops, 0.3)
    exact = _exact_last(d, delay)
    miss = abs(mpmath.mpf(float(coef[0, -1])) - exact)
    assert miss > 1e3 * abs(coef[0, -1]) * np.finfo(float).eps  # no relative bound holds
    assert miss <= err[0, -1]
    c2, rel2 = _structure_coefficients("rcm", "human", bound=True, **d)
    assert c2[-1] == coef[0, -1] and miss <= rel2[-1] * abs(c2[-1])


def test_rotation_rounding_is_in_the_parameter_scan_allowance():
    # analysis._paramscan's family in the force at the fast-turning design:
    # its Rouche allowance 1e-13 sum |c_j| alone is below the coefficient's
    # rounding from the cosine's argument
    from analysis import _paramscan

    d = _adversarial(1e3)
    fam = _paramscan._closed_form("rcm", "perfect", d, "force")
    x = np.array([F_ADV])
    coef = fam.coefficients(x)[0]          # ascending: coef[0] = T a kappa(100)
    exact = _exact_last(d, 100)
    miss = abs(mpmath.mpf(float(coef[0])) - exact)
    assert miss > 1e-13 * np.sum(np.abs(coef))   # the former allowance misses it
    assert miss <= float(fam.rounding(x)[0])     # the rounding term covers it


def _exact_lifted(d):
    """The lifted human loop's coefficients (rcm, no arm) in 50-digit mpmath
    from the same doubles: the gains and every kappa exact, the integer
    tables of symbolic.plants._merged_tables (the formula is tested against
    det(zI - A) in test_plants_multirate; here only the rounding)."""
    from symbolic.plants import _merged_tables
    from symbolic.timing import structure_of

    mpmath.mp.dps = 50
    st = structure_of(servo_period=d["servo_period"], servo_delay=d["servo_delay"],
                      sensor_period=d["sensor_period"], sensor_latency=d["sensor_latency"],
                      human_delay=d["human_delay"])
    T_, c, ct, F, s, kd, hg = (mpmath.mpf(float(d[k])) for k in (
        "servo_period", "c", "c_tau", "force", "error_scale", "k_d", "human_gain"))
    x = F * T_ * c

    def kap(age):
        return 2 * mpmath.sin(x / 2) * mpmath.cos(age * x + x / 2) / x

    N, L, dd = st.sensor_ticks, st.latency_frames, st.servo_delay_ticks
    dh, m, nt, n, fl = (st.human_delay_ticks, st.error_line, st.n_tick, st.n_states,
                        st.frame_line)
    Ta = T_ * s * F * c * kd * (1 - ct) / (1 - kd)
    gam = [mpmath.mpf(1), mpmath.mpf(-1), T_ * hg * c * ct * kap(dd)]
    km = [kap(dd + L * N + i) for i in range(N)]
    p0_rows, q_rows = _merged_tables((nt, nt - 1, m - dh), N, nt,
                                     m - (L * N if st.merged else 0), False)
    p0, Q = [mpmath.mpf(0)] * (n + 1), [mpmath.mpf(0)] * (n + 1)
    for zexp, nn, _, v in p0_rows:
        p0[n - (zexp + fl)] += v * gam[2] ** nn[0]
    for zexp, nn, i, v in q_rows:
        Q[n - zexp] += v * gam[2] ** nn[0] * (1 if i is None else km[i])
    out = [a + Ta * b for a, b in zip(p0, Q)]
    out[0] = mpmath.mpf(1)
    return out, km


def test_lifted_bound_covers_a_rotation_factor_near_zero():
    # N = 3, ages 3, 4, 5: the turn per tick with cos(4.5 x) = 0 (x ~ 210 rad)
    d = paper_design("rcm", "human")
    d.update(servo_delay=0.0, sensor_period=3 * T, sensor_latency=3 * T, human_delay=T,
             k_d=0.3, error_scale=50.0)
    mpmath.mp.dps = 50
    x0 = mpmath.pi * (300 + mpmath.mpf(1) / 2) / (4 + mpmath.mpf(1) / 2)
    d["force"] = float(x0 / (mpmath.mpf(d["c"]) * mpmath.mpf(T)))
    exact, km = _exact_lifted(d)
    assert abs(km[1]) < 1e-13 * max(abs(k) for k in km)   # kappa(4) ~ 0
    coef, rel = _structure_coefficients("rcm", "human", bound=True, **d)
    (cols, vals, _), rmax = _structure_coefficients("rcm", "human", bound="max",
                                                    narrow=True, **d)
    miss = [abs(mpmath.mpf(float(a)) - b) for a, b in zip(coef, exact)]
    assert max(m / max(abs(b), 1e-300) for m, b in zip(miss, exact)) > 1e-12  # no eps-level bound
    for m_, r, c_ in zip(miss, rel, coef):
        assert m_ <= r * abs(c_)
        assert m_ <= float(np.max(rmax)) * abs(c_) or c_ == 0.0


def test_tick_family_refuses_a_fast_turning_cone():
    # analysis.robust_ctrl's family (the controller's own dynamics: a force
    # filter) estimates its rounding from two evaluations of the same tick
    # matrices, which carry kappa as computed: where kappa's own rounding is
    # far above eps relative (here kappa(100) has the wrong sign), no family
    from analysis.robust_bnb import NoFamily, family

    d = _adversarial(1e3)
    d.pop("k_d")
    d.update(force_filter_hz=10.0, human_delay=0.0, human_gain=0.1)
    mpmath.mp.dps = 50
    x = mpmath.mpf(F_ADV) * mpmath.mpf(T) * mpmath.mpf(C_ADV)
    exact = 2 * mpmath.sin(x / 2) * mpmath.cos(100 * x + x / 2) / x
    xf = F_ADV * T * C_ADV
    computed = 2 * np.sin(xf / 2) * np.cos(100 * xf + xf / 2) / xf
    assert computed > 0 > exact
    with pytest.raises(NoFamily, match="rotation factors"):
        family("rcm", "human", d, ("human_gain",), {"human_gain": (0.1, 0.3)})


def test_stable_kd_set_of_a_fast_turning_cone_is_not_certified():
    # the D-decomposition is exact for plant_arrays' matrix, which carries
    # kappa(100) with the wrong sign here: in exact arithmetic every k_d > 0
    # is unstable (T a kappa(100) < 0, test above), the computed set is not
    from analysis.stability import stable_kd_intervals

    # servo delay 10 ticks (degree 11): exact T a kappa(10) = -9.6e-13 at k_d
    # 0.5, computed +3.8e-11 (50-digit mpmath, as above)
    d = dict(_adversarial(1e3), servo_delay=10 * T, force=F10, c=C10)
    assert _exact_last(d, 10) < 0
    d.pop("k_d")
    s = stable_kd_intervals("rcm", "perfect", **d)
    assert s.intervals and not s.certified and "rotation factors" in s.note


@pytest.mark.parametrize("task", ["rcm", "cone"])
def test_robust_set_of_a_fast_turning_cone_is_not_certified(task):
    # the Edge Theorem's box (tick-rate loop): its vertex human_gain = 0 is
    # the loop above (every k_d > 0 unstable in exact arithmetic); the set
    # (2.7e-6, 0.99999999974) was certified, and on the cone fixture
    # (1.3e-4, 0.99999999998) (audit7: its quadrature factor, the test below)
    from analysis.robust import robust_stable_kd

    d = dict(_adversarial(1e3), servo_delay=10 * T, force=F10, c=C10)
    d.pop("k_d")
    with pytest.warns(UserWarning):
        s = robust_stable_kd(task, "human", human_gain=(0.0, 1e-9), **d)
    assert s.method == "edge theorem" and s.intervals
    assert not s.certified and "rotation factors" in s.note


@pytest.mark.parametrize("param", ["k_d", "c_tau", "error_scale", "servo_delay"])
def test_stable_intervals_of_a_fast_turning_cone_are_not_certified(param):
    # audit7: stable_intervals in a parameter the factors do not depend on
    # (D-decomposition on plant_arrays' matrices), or in the servo delay
    # (eigenvalues per delay), took kappa(10) as computed: at the delay-10
    # design the exact T a kappa(10) < 0 for every k_d > 0 and c_tau < 1
    # (50-digit mpmath, above): the loop is unstable, the sets
    # [0, 0.99999999974), [0, 1], (0, 3.9e12) and {10 ticks} were certified
    from analysis.stability import stable_intervals

    d = dict(_adversarial(1e3), servo_delay=10 * T, force=F10, c=C10)
    assert _exact_last(d, 10) < 0
    d.pop(param)
    s = stable_intervals(param, "rcm", "perfect", **d)
    assert s.intervals and not s.certified and "rotation factors" in s.note
    assert s.to_dict()["certified"] is False and "NOT certified" in str(s)
    assert s.proved_piece(0.5 if param == "k_d" else
                          {"c_tau": 0.0, "error_scale": 1e3, "servo_delay": 10 * T}[param]) is None


def test_stable_kd_cli_says_why_a_set_is_not_certified(capsys):
    # the printout and the JSON carry the note (not only the flag)
    import json

    from scripts.stable_kd import main

    args = ["--task", "rcm", "--user", "perfect", "--servo-delay", repr(10 * T), "--force", repr(F10),
            "--c", repr(C10), "--c-tau", "0", "--error-scale", "1e3",
            "--sensor-period", repr(T), "--sensor-latency", "0"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "(NOT certified)" in out and "NOTE: NOT certified: the cone's rotation" in out
    assert main(args + ["--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["certified"] is False and "rotation factors" in j["note"]


def test_lmi_certificate_of_a_fast_turning_cone_is_refused():
    # audit7: the LMI's vertex matrices (plant_arrays, the lifted model)
    # carry kappa(10) as computed; at error_scale 1e9 the computed loop has
    # spectral radius 1 - 3.8e-5, robustly inside for the SDP, while the
    # exact T a kappa(10) = -9.6e-7 < 0 (50-digit mpmath): every k_d > 0 is
    # unstable.  certify_box certified k_d 0.5 and certified_kd_max 0.9919
    # over c_tau in [0, 1e-9]; now "unverified", the note says why
    from analysis.lmi import certified_kd_max, certify_box

    d = dict(_adversarial(1e9), servo_delay=10 * T, force=F10, c=C10)
    assert _exact_last(d, 10) < 0
    d.pop("k_d"), d.pop("c_tau")
    box = {"c_tau": (0.0, 1e-9)}
    r = certify_box("rcm", "perfect", k_d=0.5, box=box, time_variation="frame", **d)
    assert r.status == "unverified" and not r.certified
    assert "rotation factors" in r.note and r.note in r.claim
    m = certified_kd_max("rcm", "perfect", box=box, time_variation="frame",
                         k_d_range=(0.0, 0.9), n_scan=2, k_d_tol=0.4, **d)
    assert m.k_d_max is None and "rotation factors" in m.note


def test_fixture_cone_set_of_a_fast_turning_cone_is_not_certified():
    # audit7: the built-in fixture "cone" (the same loop by its own
    # derivation) takes its factor by 24-node quadrature: at the delay-10
    # design kappa(10) is computed 2.95e-16, exact -9.56e-17 (the closed
    # form in 50 digits; the fixture's factor matches it to 8 digits at ages
    # 0 and 1): every k_d > 0 unstable.  Both routes (the D-decomposition of
    # stable_kd_intervals, and loop_sets.loop_gain_intervals behind
    # fixture_stable_kd_intervals) certified (0, 0.99999999998)
    from analysis.fixture_stability import fixture_stable_kd_intervals
    from models.fixtures.registry import as_task
    from symbolic.fixture_derive import fixture_rotation_factor

    d = dict(_adversarial(1e3), servo_delay=10 * T, force=F10, c=C10)
    assert _exact_last(d, 10) < 0
    fx = as_task("cone")
    f = fixture_rotation_factor(fx, "perfect", "m")
    mpmath.mp.dps = 50
    x = mpmath.mpf(F10) * mpmath.mpf(T) * mpmath.mpf(C10)
    for age in (0, 1):  # the same factor as the closed form ...
        ex = 2 * mpmath.sin(x / 2) * mpmath.cos(age * x + x / 2) / x
        assert abs(float(f(C10, 0.0, 0.5, F10, 1e3, 0.0, T, age)) - float(ex)) < 1e-12
    ex = 2 * mpmath.sin(x / 2) * mpmath.cos(10 * x + x / 2) / x
    assert float(f(C10, 0.0, 0.5, F10, 1e3, 0.0, T, 10)) > 0 > ex  # ... of the wrong sign
    d.pop("k_d")
    s = fixture_stable_kd_intervals(fx, "perfect", **d)
    assert s.intervals and not s.certified and "rotation factors" in s.note
