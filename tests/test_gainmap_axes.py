"""Gain-map axes over issue 13's keywords: k_d against the force filter's
cut-off, the virtual mass and the arm mass.

Reference: closed-loop eigenvalues of symbolic.plant_arrays at every cell
(numpy), against both the map's cells and its exact boundary (the stable
k_d pieces of each column, analysis.stability): a cell farther than 1e-6
from every piece end is inside a piece iff its spectral radius is < 1.
"""

import numpy as np
import pytest

from analysis.gainmap import gain_map

ARM = dict(arm_mass=0.554, arm_damping=6.45, arm_stiffness=135.0)


@pytest.mark.parametrize("task, x, fixed", [
    ("rcm", ("force_filter_hz", 2.0, 30.0, 3), ARM),
    ("rcm", ("virtual_mass", 1e-3, 2e-2, 3), ARM),
    ("path", ("arm_mass", 0.2, 2.0, 3), dict(arm_damping=6.45, arm_stiffness=135.0,
                                              sensor_period=1 / 300,
                                              sensor_latency=1 / 300,
                                              human_delay=2 / 300)),
])
def test_kd_map_over_a_new_keyword_agrees_with_eigenvalues(task, x, fixed):
    import symbolic
    from models.params import paper_design

    y = ("k_d", 0.05, 0.995, 7) if task == "rcm" else ("k_d", 0.0, 0.9, 7)
    m = gain_map(task, "human", x=x, y=y, **fixed)
    assert len(m.boundary) == m.x.size and "analysis.stability" in m.boundary_method
    for j, (xv, pieces) in enumerate(m.boundary):
        for i, kd in enumerate(m.y):
            kw = dict(paper_design(task, "human"), **fixed)
            kw.update({x[0]: float(xv), "k_d": float(kd)})
            A = symbolic.plant_arrays(task, "human", kind="closed", **kw).A
            rho = float(np.max(np.abs(np.linalg.eigvals(A))))
            assert m.spectral_radius[i, j] == pytest.approx(rho, rel=1e-8)
            if min((abs(kd - e) for p in pieces for e in p), default=1.0) > 1e-6 \
                    and abs(rho - 1.0) > 1e-9:
                inside = any(lo <= kd < hi for lo, hi in pieces)
                assert inside == (rho < 1.0), (xv, kd, pieces, rho)
    assert m.stable.any() and (~m.stable).any()
