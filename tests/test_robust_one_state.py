"""The robust k_d set of the one-state loop (audit6): no servo delay, no
latency, no human delay, the sensor at the servo rate: ``p(z) = z - 1 + (T
a + T h) kappa(0)``, ``kappa(0) = sin(x)/x`` with ``x = F T c`` on the cone.
Stable iff ``0 < (T a + T h) kappa(0) < 2``, so over a human-gain box the
worst operator is the largest gain and the set is ``[0, k_d*)`` with ``g* =
(2 / kappa(0) - T h_max c c_tau) / (T s F c (1 - c_tau))``.  The Edge
Theorem's rank-one split raised IndexError on the 1 x 1 matrix (its
second singular value).  Reference: that closed form in 40-digit mpmath.
"""

import mpmath

from analysis.robust import robust_stable_kd

DESIGN = dict(c=5.0, force=0.8137204951107787, servo_period=1 / 300, servo_delay=0.0,
              sensor_period=1 / 300, sensor_latency=0.0, error_scale=1.0,
              c_tau=0.7417860382763402, human_delay=0.0)


def test_one_state_loop_robust_set_is_the_closed_form():
    h = (0.1571545265963172, 0.3005237804404439)
    s = robust_stable_kd("rcm", "human", human_gain=h, **DESIGN)
    mpmath.mp.dps = 40
    T, c, F, ct = (mpmath.mpf(float(DESIGN[k])) for k in ("servo_period", "c", "force", "c_tau"))
    x = F * T * c
    g = (2 * x / mpmath.sin(x) - T * mpmath.mpf(h[1]) * c * ct) / (T * F * c * (1 - ct))
    kd_star = float(g / (1 + g))
    assert s.method == "edge theorem" and s.certified
    assert len(s.intervals) == 1 and s.intervals[0][0] == 0.0
    assert abs(s.intervals[0][1] - kd_star) <= s.tolerance
    assert abs(s.worst[0]["operator"]["human_gain"] - h[1]) <= 1e-12
