"""Certified box sets whose end sits at a worst corner (analysis.robust_bnb._end_tolerance).

Regression for the design table's NOT-certified rows (paper_figs/README.md,
"For every operator of the literature's arm box"): the path with a 2.624 kg
virtual mass at 2 N and the cone with a 3.44 Hz force filter at 0.1 and
0.4 N m over 0.5-3 kg x 2-50 N s/m x 100-1000 N/m.  Their worst operator is
the corner 3 kg, 50 N s/m, 1000 N/m; with the end moved in by 1e-8 the
polynomial there is smaller on the unit circle than the family's rounding
allowance (cone at 0.1 N m: 7.1e-11 against 8.2e-10), so every cell at that
corner stayed undecided (4000 cells, NOT certified).  The end is now moved in
by the tolerance the rounding allows, and reported.

References independent of the branch and bound: closed-loop eigenvalues of
symbolic.plant_arrays at the box's vertices, at seeded interior operators and
either side of the end at the worst operator; the worst operator's own exact
point set (stable_kd_intervals at a point: D-decomposition of the plant
pencil).
"""

import itertools
import re

import numpy as np
import pytest

import symbolic
from analysis import robust_bnb, stable_kd_intervals
from analysis.stability import StabilityWarning, _design

BOX = dict(arm_mass=(0.5, 3.0), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0))
CORNER = dict(arm_mass=3.0, arm_damping=50.0, arm_stiffness=1000.0)

# the recommended settings of the design table's former NOT-certified rows
# (paper_figs/design/recommend_*_human.json, "recommended")
CASES = {
    "path-virtual-mass-2N": ("path", dict(force=2.0, virtual_mass=2.623888115708637)),
    "cone-filter-0.1Nm": ("rcm", dict(force=0.1, lever_arm=0.1,
                                      force_filter_hz=3.4405471716911693)),
    "cone-filter-0.4Nm": ("rcm", dict(force=0.4, lever_arm=0.1,
                                      force_filter_hz=3.4405471716911693)),
}


def _rho(task, kd, ops, kw):
    """Closed-loop spectral radius (eigenvalues) at gains ``kd`` for each operator."""
    out = []
    for op in ops:
        d = _design(task, "human", dict(kw, **op), func="test", exclude=("k_d",))
        A = symbolic.plant_arrays(task, "human", kind="closed", k_d=np.atleast_1d(kd), **d).A
        out.append(np.max(np.abs(np.linalg.eigvals(A)), axis=-1))
    return np.array(out)


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    task, kw = CASES[request.param]
    s = stable_kd_intervals(task, "human", **kw, **BOX)
    return task, kw, s


def test_former_not_certified_rows_are_certified(case):
    task, kw, s = case
    assert s.certified and s.method == "branch and bound", s.note
    assert len(s.intervals) == 1 and s.intervals[0][0] == 0.0
    # the tolerance achieved is reported: above the 1e-8 asked, far below the table's digits
    assert 1e-8 < s.tolerance <= 1e-5
    assert "as close as the rounding allows" in s.note
    assert f"{s.tolerance:g}" in s.note and s.to_dict()["tolerance"] == s.tolerance
    (w,) = s.worst
    assert w["end"] == "hi" and w["operator"] == pytest.approx(CORNER)


def test_end_is_the_worst_corners_own_crossing(case):
    # the corner's exact point set (D-decomposition, no branch and bound) ends there
    task, kw, s = case
    hi = s.intervals[0][1]
    own = stable_kd_intervals(task, "human", **kw, **CORNER)
    assert own.intervals[0][1] == pytest.approx(hi, abs=1e-9)


def test_certified_set_against_eigenvalues(case):
    # inside: every vertex and seeded interior operator stable at points of the set up
    # to the end moved in by the tolerance; at the end: the worst operator crosses
    task, kw, s = case
    hi = s.intervals[0][1]
    verts = [dict(zip(BOX, v)) for v in itertools.product(*BOX.values())]
    rng = np.random.default_rng(13)
    inner = [{a: float(rng.uniform(*BOX[a])) for a in BOX} for _ in range(3)]
    kds = [1e-3, 0.5 * hi, hi - 2 * s.tolerance]
    assert np.all(_rho(task, kds, verts + inner, kw) < 1.0)
    below, above = _rho(task, [hi - 1e-5, hi + 1e-5], [CORNER], kw)[0]
    assert below < 1.0 < above


def test_without_the_widened_end_the_corner_stays_undecided(monkeypatch):
    # the cause, shown: end tolerance held at 1e-8 (cap 1e-8), a small work bound
    monkeypatch.setattr(robust_bnb, "_TOL_MAX", 1e-8)
    monkeypatch.setattr(robust_bnb, "_MAX_CELLS", 64)
    task, kw = CASES["cone-filter-0.4Nm"]
    with pytest.warns(StabilityWarning, match="NOT certified"):
        s = stable_kd_intervals(task, "human", **kw, **BOX)
    assert not s.certified and s.tolerance == 1e-8
    assert "even with the end moved in by 1e-08" in s.note
    # the undecided sub-box is the worst corner's
    assert re.search(r"arm_mass [\d.]+:3, arm_damping [\d.]+:50, arm_stiffness [\d.]+:1000",
                     s.note), s.note[:300]
