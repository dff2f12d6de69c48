"""Certified force / c scans of fixtures whose frame turns (analysis/_paramscan.py).

The Rouche scan of the paper's cone, generalised to any fixture whose
per-tick factor has the cone's form with ``alpha = c F T sigma_rate`` (a
circle: ``c F T / R``).  References: the paper's own ``"rcm"`` scan (its
closed form written by hand, ``symbolic/DERIVATION.md`` section 9) for the
cone fixture, whose factors come from the generic derivation's quadrature;
the closed-loop spectral radius of the plant (eigenvalues) on a grid and
either side of every boundary for the circle.
"""

import warnings

import numpy as np
import pytest

import symbolic
from analysis import stable_intervals
from models.fixtures import Circle, Cone
from models.params import paper_design


@pytest.mark.parametrize("user", ["perfect", "human"])
def test_cone_fixture_force_scan_is_the_papers(user):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no fallback to the uncertified grid
        a = stable_intervals("force", Cone(), user, k_d=0.5)
    b = stable_intervals("force", "rcm", user, k_d=0.5)
    assert a.method == b.method == "rouche" and a.certified and b.certified
    assert len(a.intervals) == len(b.intervals)
    for (a0, a1), (b0, b1) in zip(a.intervals, b.intervals):
        assert a0 == pytest.approx(b0, rel=1e-9, abs=1e-9)
        assert a1 == pytest.approx(b1, rel=1e-9)


def _rho(task, user, **kw):
    pa = symbolic.plant_arrays(task, user, kind="closed", **kw)
    return np.max(np.abs(np.linalg.eigvals(pa.A)), axis=-1)


def test_circle_operator_scan_is_the_uncertified_grid_and_says_so():
    # the circle's operator term turns by another factor than the cone's
    # (at age 1: 1 - 4.15e-6 against kappa(1) = 1 - 2.07e-6 at 2 N), so the
    # closed form does not apply and the grid runs, NOT certified
    c = Circle(radius=0.02)
    with pytest.warns(Warning, match="uncertified eigenvalue grid"):
        st = stable_intervals("force", c, "human", k_d=0.05, sensor_period=1 / 300,
                              sensor_latency=0.0, grid_size=50)
    assert not st.certified and st.note.startswith("NOT certified")


@pytest.mark.parametrize("param", ["force", "c"])
def test_circle_scan_is_certified_against_eigenvalues(param):
    c = Circle(radius=0.02)
    user = "perfect"
    fixed = dict(k_d=0.05)
    nominal = float(paper_design(c, user)[param])
    hi = 60.0 * nominal
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        st = stable_intervals(param, c, user, bounds=(0.0, hi), **fixed)
    assert st.method == "rouche" and st.certified
    kw = dict(paper_design(c, user), **fixed)
    kw.pop(param)
    xs = np.linspace(hi / 500, hi, 500)
    rho = _rho(c, user, **{param: xs}, **kw)
    ends = np.array([e for p in st.intervals for e in p])
    far = np.min(np.abs(xs[:, None] - ends[None, :]), axis=1) > 1e-3 * hi
    inside = np.zeros(xs.size, bool)
    for a, b in st.intervals:
        inside |= (xs > a) & (xs < b)
    assert np.array_equal((rho < 1)[far], inside[far])
    for e in ends:
        if 0.0 < e < hi:
            r = _rho(c, user, **{param: np.array([e * (1 - 1e-7), e * (1 + 1e-7)])}, **kw)
            assert (r[0] - 1) * (r[1] - 1) < 0, (e, r)
