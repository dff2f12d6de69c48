"""The trade-off figure (analysis.tradeoff.plot_controller_tradeoff) drawn
from the shipped JSON of paper_figs/design (no computation).

References, none from the code under test: the design costs and k_d stored
in paper_figs/design/recommend_path_human.json (force filter 50.37 Hz at
extra force 7.19e-4 and velocity loop 50.58 Hz at 7.12e-4, both at k_d 0.08:
0.004 decade apart, one point at the figure's scale; virtual mass at 8.6e-3,
a decade away) and the gain-margin curve's range there (1.56-2.75, inside
one decade, so its labels are minor-tick labels).
"""

import json
import os

import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def path_tradeoff():
    with open(os.path.join(ROOT, "paper_figs", "design", "recommend_path_human.json"),
              encoding="utf-8") as fh:
        t = json.load(fh)
    return t.get("result", t)


def test_coincident_design_stars_nest(path_tradeoff):
    from analysis.tradeoff import _design_stars

    t = path_tradeoff
    costs = {d["variable"]: d["recommended_cost"] - 1.0 for d in t["designs"]}
    assert abs(costs["force_filter_hz"] / costs["velocity_bandwidth_hz"] - 1) < 0.02
    stars = {v: (x, y, ms) for v, x, y, ms in _design_stars(t)}
    assert set(stars) == set(costs)
    ff, vm, vl = (stars[k][2] for k in ("force_filter_hz", "virtual_mass",
                                        "velocity_bandwidth_hz"))
    assert ff > vl  # drawn first, larger: the one drawn over it leaves a rim
    assert vm == vl  # alone: the plain size
    # far apart: every star the plain size
    far = json.loads(json.dumps(t))
    far["designs"][2]["recommended_cost"] = 1.1
    assert len({ms for *_, ms in _design_stars(far)}) == 1


def test_figure_stars_and_plain_log_labels(path_tradeoff):
    import matplotlib.pyplot as plt

    from analysis.tradeoff import plot_controller_tradeoff

    fig = plot_controller_tradeoff(path_tradeoff)
    try:
        fig.canvas.draw()
        ax1, ax2 = fig.axes[:2]
        sizes = sorted(ln.get_markersize() for ln in ax1.get_lines()
                       if ln.get_marker() == "*")
        assert len(sizes) == 3 and sizes[0] < sizes[-1]
        minor = [tl.get_text() for tl in ax2.get_yticklabels(minor=True) if tl.get_text()]
        assert "2" in minor and "2.4" in minor
        assert not any("times" in s or "^" in s for s in minor), minor
    finally:
        plt.close(fig)
