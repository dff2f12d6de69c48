"""The short closed forms' coefficient rounding bound (audit5): where two
terms of a coefficient cancel, the certificates' default box
``10 (nd + 1) eps |c_j|`` does not cover the coefficient's rounding, so the
map's polynomial route takes every closed form's own bound
(``bound="max"``) and sends a group past 1e-12 to the eigenvalue route.

References: the coefficient ``T a - 1`` of the path loop without delays
(``p(z) = z - (1 - T a)``, ``a = c (1 - c_tau) F s k_d / (1 - k_d)``, the
gain map's docstring) evaluated in 50-digit mpmath from the same inputs;
the root ``1 - T a`` for the verdict.
"""

import mpmath
import numpy as np

from analysis.spectral import _spectral_radius
from models.params import paper_design
from symbolic.plants import _structure_coefficients

#: The path loop without delays, N = 1 (degree 1).
N1 = dict(servo_delay=0.0, sensor_period=1 / 300, sensor_latency=0.0)


def _cancelling_design():
    p = paper_design("path", "perfect")
    p.update(N1)
    g = p["servo_period"] * p["c"] * (1 - p["c_tau"]) * p["force"] * p["error_scale"]
    kd0 = 1.0 / (1.0 + g)  # T a = 1 there: the coefficient cancels to ~0
    p["k_d"] = kd0 * (1.0 + np.array([-1e-3, -1e-4, -1e-6, 0.0, 1e-6, 1e-4, 1e-3]))
    return p


def _exact_c1(p, kd):
    mpmath.mp.dps = 50
    T, c, ct, F, s = (mpmath.mpf(float(p[k])) for k in
                      ("servo_period", "c", "c_tau", "force", "error_scale"))
    kd = mpmath.mpf(float(kd))
    return T * s * F * c * kd * (1 - ct) / (1 - kd) - 1


def test_short_form_bound_covers_the_cancelled_coefficient():
    p = _cancelling_design()
    (cols, vals, _), rel = _structure_coefficients("path", "perfect", narrow=True,
                                                   bound=True, **p)
    (_, vals_m, _), rel_max = _structure_coefficients("path", "perfect", narrow=True,
                                                      bound="max", **p)
    np.testing.assert_array_equal(vals, vals_m)  # the same coefficients
    assert list(cols) == [0, 1]
    err = np.array([abs(float(mpmath.mpf(float(v)) - _exact_c1(p, kd)))
                    for v, kd in zip(vals[:, 1], p["k_d"])])
    box_default = 10 * 2 * np.finfo(float).eps * np.abs(vals[:, 1])
    assert np.all(err <= rel[:, 1] * np.abs(vals[:, 1]))  # the bound holds
    assert np.any(err > box_default)  # the default box alone would not
    assert float(rel.max()) <= float(rel_max) <= float(rel.max()) * (1 + 1e-15)


def test_cancelling_group_is_not_certified_and_its_verdicts_are_proved():
    p = _cancelling_design()
    rho, _, note, _, v = _spectral_radius("path", "perfect", method="auto", verdict=True,
                                          **p)
    assert "not certified" in note and not v.radius_certified.any()
    assert v.proved.all() and v.n_stein > 0
    root = [-_exact_c1(p, kd) for kd in p["k_d"]]  # p(z) = z + c1: its root -c1
    np.testing.assert_array_equal(v.stable, [abs(r) < 1 for r in root])
    np.testing.assert_allclose(rho, [abs(float(r)) for r in root], rtol=0, atol=1e-12)
