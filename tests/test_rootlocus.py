"""Root locus in k_d (analysis.rootlocus): crossings against closed forms,
loci against plant eigenvalues, the plot's artists."""

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

import symbolic
from analysis.rootlocus import kd_root_locus, plot_root_locus
from analysis.stability import stable_kd_intervals
from models.params import paper_design

T = 1.0 / 300.0


def _eigs(task, user, k_d):
    d = paper_design(task, user)
    d.pop("k_d")
    return np.linalg.eigvals(symbolic.plant_arrays(task, user, k_d=k_d, **d).A)


def _max_set_distance(P, lam):
    return float(np.max(np.min(np.abs(P[:, :, None] - lam[:, None, :]), axis=2)))


def test_cone_perfect_crossing_closed_form():
    # z^2 - z + T a kappa(1): unit-circle pair at T a kappa(1) = 1,
    # z = e^{+-j pi/3}; g = 300 / kappa(1), with the rotating error frame's
    # kappa(A) = (sin((A + 1) alpha) - sin(A alpha)) / alpha, alpha = c F T
    # (hand derivation in tests/test_symbolic_rotating_frame.py)
    alpha = 5.0 * 0.2 * T
    g = 300.0 / ((math.sin(2 * alpha) - math.sin(alpha)) / alpha)
    rl = kd_root_locus("rcm", "perfect", n=60)
    assert rl.method == "control.root_locus_map"
    assert rl.control_max_error < 1e-9
    ((k, z),) = rl.crossings
    assert k == pytest.approx(g / (1 + g), abs=1e-12)
    assert z == pytest.approx(np.exp(1j * math.pi / 3), abs=1e-12)
    # the grid is refined around the crossing (python-control's default is not)
    assert np.min(np.abs(rl.k_d - k)) < 1e-12
    assert np.sum(np.abs(rl.k_d - k) < 1e-6) >= 5
    # loci = eigenvalues of the plant (independent), stability flags = the set
    assert _max_set_distance(rl.poles, _eigs("rcm", "perfect", rl.k_d)) < 1e-9
    sset = stable_kd_intervals("rcm", "perfect")  # once, not once per k_d
    inside = np.array([sset.contains(x) for x in rl.k_d])
    off = np.abs(rl.k_d - k) > 1e-9
    np.testing.assert_array_equal(rl.stable[off], inside[off])
    assert np.allclose(rl.gains, rl.k_d / (1 - rl.k_d))


def test_high_order_loop_falls_back_to_eigenvalues():
    # python-control's loci come from polynomial roots: inaccurate for the
    # 47-state cooperative path loop; the eigenvalues are used instead
    k = np.linspace(0.0, 0.3, 40)
    rl = kd_root_locus("path", "human", k_d=k)
    assert rl.control_max_error > 1e-6 and rl.method == "eigvals"
    lam = _eigs("path", "human", rl.k_d)
    assert _max_set_distance(rl.poles, lam) < 1e-12
    (kc, zc), = rl.crossings
    assert kc in rl.k_d  # crossings are added to a given grid
    i = int(np.nonzero(rl.k_d == kc)[0][0])
    assert np.min(np.abs(rl.poles[i] - zc)) < 1e-7
    assert abs(zc) == pytest.approx(1.0, abs=1e-12)


def test_plot_root_locus_artists():
    rl = kd_root_locus("rcm", "perfect", n=60)
    fig, ax = plt.subplots()
    art = plot_root_locus(rl, ax=ax)
    x, y = art["circle"].get_data()
    np.testing.assert_allclose(np.hypot(x, y), 1.0, atol=1e-12)
    assert len(art["loci"]) == rl.poles.shape[1]
    off = art["crossings"].get_offsets()
    z = rl.crossings[0][1]
    np.testing.assert_allclose(sorted(off[:, 1]), sorted([z.imag, -z.imag]), atol=1e-12)
    texts = [t.get_text() for t in art["labels"]]
    assert any(t.startswith("k_d=0.99667") for t in texts)
    # k_d labels: the requested values; those whose poles nearly coincide
    # (0.05 .. 0.9 all sit next to z = 1 on the cone) share one label
    values = [t for t in texts if not t.startswith("k_d=")]
    assert values == ["0.05-0.9", "0.99"]
    # the label sits on the pole at exactly 0.99 (interpolated between grid
    # points; against the eigenvalues at k_d = 0.99 itself)
    lab = [t for t in art["labels"] if t.get_text() == "0.99"][0]
    exact = kd_root_locus("rcm", "perfect", k_d=[0.99]).poles[0]
    zl = complex(*lab.xy)
    assert np.min(np.abs(exact - zl)) < 1e-9
    np.testing.assert_allclose(art["open_loop"].get_offsets()[:, 0], rl.poles[0].real)


def test_root_locus_labels_do_not_overlap():
    """Regression: analysis_root_locus.png had its k_d labels on each other."""
    for task, user, kw, labels in (("rcm", "perfect", {}, (0.9, 0.98, 0.99)),
                                   ("path", "perfect", {"sensor_latency": 0.0},
                                    (0.1, 0.2, 0.3)),
                                   ("path", "human", {}, (0.05, 0.1, 0.15, 0.2))):
        rl = kd_root_locus(task, user, n=120, **kw)
        fig, ax = plt.subplots(figsize=(6, 6))
        art = plot_root_locus(rl, ax=ax, labels=labels)
        fig.canvas.draw()
        boxes = [t.get_window_extent() for t in art["labels"]]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not boxes[i].overlaps(boxes[j]), (task, user, i, j)
        plt.close(fig)


def test_bad_input():
    with pytest.raises(ValueError, match="k_d"):
        kd_root_locus("rcm", "perfect", k_d=[0.1, 1.2])
    with pytest.raises(ValueError, match="n=1"):
        kd_root_locus("rcm", "perfect", n=1)
    with pytest.raises(TypeError, match="colour"):
        kd_root_locus("rcm", "perfect", colour="red")
