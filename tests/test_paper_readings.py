"""Readings of the paper's numbers (analysis/paper_readings.py).

References: the paper's Tables I-II with the pixel size of section V (the
conversions written out here by hand); the cone's closed form
z^2 - z + T a = 0 (crossing at T a = 1, i.e. a* = 300 /s at 300 Hz); the
closed-form arm loop of analysis.full_model.arm_admittance_radius.
"""

import math

import numpy as np
import pytest

from analysis.full_model import arm_admittance_radius
from analysis.paper_readings import (
    PAPER_TABLES,
    cone_gain_ranges,
    error_readings,
    kd_gap_split,
)

PITCH_MM = math.sqrt(0.002)     # section V: 1 pixel = 0.002 mm^2
ARC_MM = 161.342                # models.tasks.SinePath docstring (elliptic integral)


def test_both_readings_of_table_two():
    r = error_readings(2, ours_distance_m=[6.8e-6, 9.4e-6, 15.3e-6])
    # reading B: px x pitch / (time x 30 frames/s); the paper's own cells
    for (ct, t, _, px, _), got in zip(PAPER_TABLES[2], r.frame_sum_distance_m):
        assert got * 1e3 == pytest.approx(px * PITCH_MM / (30 * t), rel=1e-12)
    np.testing.assert_allclose(r.frame_sum_distance_m * 1e3, [0.0073, 0.0111, 0.0202],
                               atol=5e-5)
    # reading A: px x 0.002 mm^2 / arc
    np.testing.assert_allclose(r.area_distance_m * 1e3,
                               np.array([59.069, 89.774, 176.55]) * 0.002 / ARC_MM,
                               rtol=1e-5)
    # the consequence: 7-9x apart under A, within 25 % under B
    assert np.all((r.ratio_area > 6.5) & (r.ratio_area < 10))
    assert np.all((r.ratio_frame_sum > 0.75) & (r.ratio_frame_sum < 1.0))


def test_readings_bad_input():
    with pytest.raises(ValueError, match="table"):
        error_readings(3)
    with pytest.raises(ValueError, match="ours_distance_m"):
        error_readings(1, ours_distance_m=[1.0, 2.0])
    with pytest.raises(ValueError, match="arc_length_m"):
        error_readings(1, arc_length_m=-1.0)


def test_gap_split_is_unit_invariant():
    x = kd_gap_split()
    # exact and order-free
    assert x.log_ratio == pytest.approx(x.log_a_ratio - x.log_b_ratio, abs=1e-12)
    assert x.share_timing + x.share_gain == pytest.approx(1.0, abs=1e-12)
    # a* is a rate: the same whatever unit the path error is counted in
    a = [u.a_star_base for u in x.units]
    np.testing.assert_allclose(a, a[0], rtol=1e-9)
    # ... while the limit in k_d flips the ranking: in metres the path
    # tolerates more than the cone
    assert x.units[0].log_ratio > 0 > x.units[-1].log_ratio
    # cone: z^2 - z + T a kappa = 0 crosses at T a kappa = 1 (kappa = 1 - 1.3e-5)
    assert x.a_star[1] == pytest.approx(300.0, rel=2e-5)
    # b = c (1 - c_tau) F s: path 0.004 x 0.7 x 2 x 22360.68, cone 5 x 1 x 0.2 x 1
    assert x.b == pytest.approx((0.004 * 0.7 * 2 * 22360.679775, 1.0), rel=1e-9)


def test_cone_ranges_and_the_arm():
    r = cone_gain_ranges()
    assert r.kd_star["perfect"] == pytest.approx(0.996678, abs=1e-6)
    assert 0.997 < r.kd_star["human"] < 0.998
    # the arm's own loop is unstable on the cone (closed form radius 1.789):
    # no k_d is stable
    assert arm_admittance_radius("rcm") > 1.0
    assert math.isnan(r.kd_star["human + arm"])


def test_gap_figure_puts_the_unit_invariant_split_first():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.validate import explain_kd_gap, plot_kd_gap

    x = explain_kd_gap(("path", "human"), ("rcm", "perfect"))
    sp = kd_gap_split()
    fig, axes = plt.subplots(1, 2)
    plot_kd_gap(x, axes, split=sp)
    labels = [t.get_text() for t in axes[0].get_yticklabels()]
    # the split rows are the top two (the ticks are set top-down)
    assert labels[:2] == ["a*: timing, operator", "1/b: gain per unit g"]
    bars = sorted(axes[0].patches, key=lambda r: -r.get_y())[:2]
    assert sum(b.get_width() for b in bars) == pytest.approx(x.total_log_ratio, abs=1e-9)
    plt.close(fig)
