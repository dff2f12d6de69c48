"""Soundness of the stable sets: no false "stable" (issues 10 and 11).

References are independent of the code under test:

* the cone's characteristic polynomial ``z^2 - z + x``, ``x = sin 2a - sin a``,
  ``a = c F T`` (``symbolic/DERIVATION.md`` section 9, one servo tick of
  delay, rotation factor ``kappa(1)``) and Jury's conditions for a monic
  quadratic (stable iff ``0 < x < 1``);
* the lifted path's polynomial ``z^3 - z^2 + T a (9 z + 1)`` (section 9,
  ``d = 1``, ``N = 10``, ``L = 1``) with its roots by ``numpy.roots``;
* eigenvalues of the plant matrix (``symbolic.plant_arrays``) at random
  points inside every piece and inside every gap (the property test).
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq

import symbolic
from analysis import margins, stable_intervals, stable_kd_intervals
from analysis._common import _spectral_radius
from analysis.stability import StabilityWarning, _design
from models.params import SERVO_PERIOD, paper_design

T = SERVO_PERIOD


def _rho(task, user, design, param, x):
    kw = dict(design)
    kw[param] = np.atleast_1d(np.asarray(x, dtype=float))
    return _spectral_radius(symbolic.plant_arrays(task, user, kind="closed", **kw).A)


# ---------------------------------------------------------------- issue 10
def _cone_reference_pieces(c, period):
    """Pieces of ``0 < sin 2a - sin a < 1`` in F on ``(0, period)``, a = c F T."""
    def x(F):
        a = c * F * T
        return math.sin(2 * a) - math.sin(a)

    F = np.linspace(0.0, period, 200_001)
    roots = []
    for f in (x, lambda F: x(F) - 1.0):
        v = np.array([f(t) for t in F[1:-1]])
        for i in np.nonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0]:
            roots.append(brentq(f, F[i + 1], F[i + 2], xtol=1e-13))
    edges = np.concatenate([[0.0], np.sort(roots), [period]])
    pieces = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = x(0.5 * (a + b))
        if 0.0 < m < 1.0:
            pieces.append((a, b))
    return pieces


def test_cone_force_scan_is_the_characteristic_polynomial_set():
    # the false piece of issue 10: (376.99, inf) was reported stable; the
    # characteristic polynomial has pieces (0, 62.83), (188.5, 209.8),
    # (282.7, 314.2) repeating every 2 pi / (c T) = 376.99 N m
    res = stable_intervals("force", "rcm", "perfect", k_d=0.5)
    c = paper_design("rcm", "perfect")["c"]
    period = 2 * math.pi / (c * T)
    assert res.method == "rouche" and res.certified
    assert res.period == pytest.approx(period, rel=1e-12)
    ref = _cone_reference_pieces(c, period)
    assert len(res.intervals) == len(ref) == 3
    for (a, b), (ra, rb) in zip(res.intervals, ref):
        assert a == pytest.approx(ra, rel=1e-8, abs=1e-7)
        assert b == pytest.approx(rb, rel=1e-8)
    assert res.tolerance <= 1e-8
    # the eigenvalue checks: radius 1.12 at 445 N m, 0.75 at 200 N m
    d = _design("rcm", "perfect", dict(k_d=0.5), func="t", exclude=("force",))
    r = _rho("rcm", "perfect", d, "force", [445.0, 200.0, 380.0, 2 * period + 200.0])
    assert r[0] > 1.1 and r[1] < 0.76
    assert not res.contains(445.0) and res.contains(200.0)
    assert res.contains(380.0) and r[2] < 1.0          # next period
    assert res.contains(2 * period + 200.0) and r[3] < 1.0
    assert not any(math.isinf(hi) for _, hi in res.intervals)
    text = res.describe("N m")
    assert "repeating every 376.99" in text and "certified" in text
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["certified"] is True and d["period"] == pytest.approx(period)
    assert d["searched"] == [0.0, pytest.approx(period)]


def test_cone_force_scan_with_operator_is_bounded_and_says_so():
    # not periodic (the operator's term decays like 1/F): a finite searched
    # range, nothing claimed above it; eigenvalues at piece midpoints and
    # gap midpoints (independent of the closed form)
    res = stable_intervals("force", "rcm", "human", k_d=0.08, human_delay=2 * T)
    assert res.method == "rouche" and res.certified and res.period is None
    lo_s, hi_s = res.searched
    assert lo_s == 0.0 and math.isfinite(hi_s)
    assert all(hi <= hi_s for _, hi in res.intervals)
    assert not res.contains(hi_s * 1.5)            # not searched: not claimed
    assert "nothing is claimed above" in res.describe()
    d = _design("rcm", "human", dict(k_d=0.08, human_delay=2 * T), func="t",
                exclude=("force",))
    edges = [lo_s] + [e for p in res.intervals for e in p] + [hi_s]
    keep = np.diff(edges) > 1e-6
    mids = (0.5 * (np.array(edges[:-1]) + np.array(edges[1:])))[keep]
    inside = np.array([res.contains(m) for m in mids])
    rho = _rho("rcm", "human", d, "force", mids)
    assert inside.any() and not inside.all()
    np.testing.assert_array_equal(rho < 1.0, inside)


def test_grid_fallback_reports_its_search_range_and_is_not_certified():
    # the lifted path with the operator has no closed form in human_gain
    with pytest.warns(StabilityWarning, match="uncertified"):
        res = stable_intervals("human_gain", "path", "human", grid_size=200)
    assert res.method == "grid+brentq" and not res.certified
    assert res.searched is not None and math.isfinite(res.searched[1])
    assert res.resolution == pytest.approx(res.searched[1] / 199)
    assert all(math.isfinite(hi) for _, hi in res.intervals)
    assert "NOT certified" in res.note and "NOT certified" in res.describe()
    d = res.to_dict()
    assert d["certified"] is False and d["resolution"] == pytest.approx(res.resolution)
    assert not res.contains(10 * res.searched[1])


# ---------------------------------------------------------------- property
def _random_designs(rng, n):
    out = []
    for _ in range(n):
        kind = rng.integers(4)
        d = {}
        if kind == 0:     # cone, perfect, N = 1, force or c
            task, user = "rcm", "perfect"
            d.update(servo_delay=int(rng.integers(0, 4)) * T, k_d=rng.uniform(0.05, 0.95),
                     c_tau=rng.uniform(0, 0.6))
            param = ["force", "c"][rng.integers(2)]
        elif kind == 1:   # cone, perfect, lifted
            task, user = "rcm", "perfect"
            N = int(rng.integers(2, 5))
            d.update(sensor_period=N * T, sensor_latency=int(rng.integers(0, 2)) * N * T,
                     servo_delay=int(rng.integers(0, 2 * N)) * T,
                     k_d=rng.uniform(0.05, 0.95))
            param = ["force", "c"][rng.integers(2)]
        elif kind == 2:   # cone, operator, N = 1
            task, user = "rcm", "human"
            d.update(servo_delay=int(rng.integers(0, 3)) * T,
                     human_delay=int(rng.integers(0, 4)) * T,
                     human_gain=rng.uniform(0.05, 2.0), c_tau=rng.uniform(0.1, 0.6),
                     k_d=rng.uniform(0.05, 0.9))
            param = ["force", "c"][rng.integers(2)]
        else:             # the D-decomposition: path in k_d or force
            task, user = "path", ["perfect", "human"][rng.integers(2)]
            d.update(force=rng.uniform(0.5, 5.0))
            if user == "human":
                d.update(human_delay=int(rng.integers(0, 12)) * T)
            param = ["k_d", "force"][rng.integers(2)]
            if param == "force":
                d.update(k_d=rng.uniform(0.01, 0.5))
                d.pop("force")
        out.append((task, user, param, d))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_property_pieces_stable_gaps_unstable_by_eigenvalues(seed):
    # every reported piece is stable at random interior points and every gap
    # of the searched range unstable, by the eigenvalues of the plant
    rng = np.random.default_rng(seed)
    for task, user, param, d in _random_designs(rng, 5):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", StabilityWarning)
            if param == "k_d":
                res = stable_kd_intervals(task, user, **d)
            else:
                res = stable_intervals(param, task, user, **d)
        assert res.certified, (task, user, param, d, res.method)
        design = _design(task, user, d, func="t", exclude=(param,))
        lo_s, hi_s = res.searched if res.searched is not None else res.bounds
        if math.isinf(hi_s):
            hi_s = max([lo_s + 10.0] + [4 * e for p in res.intervals for e in p
                                          if math.isfinite(e)])
        edges = sorted({lo_s, hi_s} | {min(max(e, lo_s), hi_s)
                                       for p in res.intervals for e in p})
        pts = []
        for a, b in zip(edges[:-1], edges[1:]):
            sc = res.tolerance * max(1.0, abs(a), abs(b))
            if b - a <= 4 * sc:
                continue
            pts.extend(rng.uniform(a + 2 * sc, b - 2 * sc, 3))
        pts = np.array(pts)
        if param == "k_d":
            pts = pts[pts < 1.0]
        if param in ("force", "c"):
            pts = pts[pts > 0.0]
        if res.period is not None:  # and beyond the period
            pts = np.concatenate([pts, pts + res.period * rng.integers(1, 5, pts.size)])
        rho = _rho(task, user, design, param, pts)
        inside = np.array([res.contains(p) for p in pts])
        bad = (rho < 1.0) != inside
        assert not np.any(bad), (task, user, param, d, pts[bad], rho[bad], res.intervals)


# ---------------------------------------------------------------- issue 11
def _path_perfect_kd_star(force):
    """k_d* of z^3 - z^2 + T a (9 z + 1) (lifted path, perfect user)."""
    d = paper_design("path", "perfect")

    def f(Ta):
        return np.max(np.abs(np.roots([1.0, -1.0, 9 * Ta, Ta]))) - 1.0

    Ta = brentq(f, 1e-3, 0.5, xtol=1e-16, rtol=1e-15)
    g = Ta / (d["servo_period"] * d["c"] * (1 - d["c_tau"]) * force * d["error_scale"])
    return g / (1 + g)


@pytest.mark.parametrize("force", [2.0, 1e11, 1e12, 1e14])
def test_stable_kd_at_extreme_loop_gain(force):
    # issue 11: at 1e12 N the set came back empty (a 1e-12 absolute snap
    # dropped the crossing at k_d ~ 4.7e-13); reference: the cubic's roots
    res = stable_kd_intervals("path", "perfect", force=force)
    ref = _path_perfect_kd_star(force)
    assert len(res.intervals) == 1
    lo, hi = res.intervals[0]
    assert lo == 0.0 and hi == pytest.approx(ref, rel=1e-9)
    assert res.closed[0] == (False, False)  # k_d = 0: integrator, radius 1


def test_margins_inside_a_piece_within_rounding_of_its_end():
    # k_d = 1e-300: the radius rounds to 1, but (0, k_d*) is stable (the
    # cubic has every root inside for 0 < T a < T a*): stable and certified
    m = margins("path", "perfect", k_d=1e-300)
    assert m.stable and m.verified
    assert m.checks["spectral_radius_rounds_to_1"] is True
    assert m.kd_min == 0.0 and m.kd_max == pytest.approx(_path_perfect_kd_star(2.0), rel=1e-9)
    m = margins("path", "perfect", force=1e12, k_d=2.4e-13)
    assert m.stable and m.verified and m.kd_max == pytest.approx(
        _path_perfect_kd_star(1e12), rel=1e-9)


def test_closed_end_at_kd_zero_agrees_with_eigenvalues_and_margins():
    # path/human at k_d = 0: radius 0.987 (eigenvalues) -> the piece is [0, hi)
    d = _design("path", "human", {}, func="t", exclude=("k_d",))
    assert _rho("path", "human", d, "k_d", [0.0])[0] < 0.99
    res = stable_kd_intervals("path", "human")
    assert res.closed[0] == (True, False) and res.contains(0.0)
    assert res.describe().startswith("[0, ")
    m = margins("path", "human", k_d=0.0)
    assert m.stable and m.verified and m.kd_min == 0.0 and m.kd_max == res.intervals[0][1]
    # path/perfect at k_d = 0: radius 1 (the integrator) -> open
    perfect = stable_kd_intervals("path", "perfect")
    assert perfect.closed[0] == (False, False) and not perfect.contains(0.0)
    assert not margins("path", "perfect", k_d=0.0).stable


def test_gate_fails_a_design_whose_stability_is_not_certified(monkeypatch):
    # the pass rule: stable by eigenvalues without an exact piece must FAIL
    import dataclasses

    import analysis.gate as gate
    import analysis.gate.check as gate_check  # where check_design calls margins

    real = gate_check.margins
    seen = {}

    def recorded(task, user, **kw):  # the real margins, kept for the second check
        seen[task, user, repr(sorted(kw.items()))] = out = real(task, user, **kw)
        return out

    def uncertified(task, user, **kw):  # stable by eigenvalues, in no piece
        m = seen.get((task, user, repr(sorted(kw.items()))))
        if m is None:
            m = real(task, user, **kw)
        return dataclasses.replace(m, kd_min=None, kd_max=None)

    design = dict(task="path", user="human", k_d=0.08)
    monkeypatch.setattr(gate_check, "margins", recorded)
    assert gate.check_design(design).passed
    assert seen  # the gate's margins went through here
    monkeypatch.setattr(gate_check, "margins", uncertified)
    check = gate.check_design(design)
    assert not check.passed and any("not certified" in f for f in check.failures)


def test_cone_force_without_servo_delay_is_not_taken_as_affine():
    # found by the property test: with d = 0 the cone's plant is 1 - X,
    # X = T a kappa(0) = (1 - c_tau) g sin(a), a = c F T, whose curvature at
    # the nominal 0.2 N m (a = 0.003) passed the affine check on nearby
    # samples, and the D-decomposition of the wrong affine model reported
    # (1339.9, inf) N m stable.  Reference: 0 < X < 2 iff 0 < a < pi (mod 2 pi)
    k_d, c_tau = 0.1585192017077151, 0.5245827707481215
    res = stable_intervals("force", "rcm", "perfect", servo_delay=0.0, k_d=k_d,
                           c_tau=c_tau)
    c = paper_design("rcm", "perfect")["c"]
    assert res.method == "rouche" and res.certified
    assert len(res.intervals) == 1
    assert res.intervals[0][0] == 0.0
    assert res.intervals[0][1] == pytest.approx(math.pi / (c * T), rel=1e-8)
    assert res.period == pytest.approx(2 * math.pi / (c * T), rel=1e-12)
    assert not res.contains(1400.0)   # a = 23.3 rad = 3 pi + 2.4 (mod 2 pi): X < 0


def test_gain_map_cells_agree_with_pieces_including_kd_zero():
    # issue 11: cells at k_d = 0 were stable outside every (open) piece; the
    # boundary now carries closed ends, and cells (eigenvalues) agree with it
    from analysis.gainmap import gain_map

    m = gain_map("path", "human", x=("force", 1.0, 4.0, 3), y=("k_d", 0.0, 0.4, 9),
                 method="eigvals")
    for j, (xv, pieces) in enumerate(m.boundary):
        inside = np.zeros(m.y.size, dtype=bool)
        for (lo, hi), (c_lo, c_hi) in zip(pieces, m.boundary_closed[j]):
            inside |= ((m.y > lo) | (c_lo & (m.y == lo))) & ((m.y < hi) | (c_hi & (m.y == hi)))
        np.testing.assert_array_equal(inside, m.stable[:, j])
        assert m.stable[0, j]                       # k_d = 0: radius 0.987
    d = m.boundary_dict()
    assert d["boundary"][0]["closed"][0] == [True, False]


def test_gain_map_cone_force_axis_repeats_the_period():
    # the cone's force boundary from the certified scan, repeated over the
    # map's range; cells (eigenvalues) agree
    from analysis.gainmap import gain_map

    m = gain_map("rcm", "perfect", x=("k_d", 0.3, 0.5, 2), y=("force", 10.0, 800.0, 41),
                 method="eigvals")
    assert "rouche" in m.boundary_method
    for j, (xv, pieces) in enumerate(m.boundary):
        inside = np.zeros(m.y.size, dtype=bool)
        for lo, hi in pieces:
            inside |= (m.y > lo) & (m.y < hi)
        np.testing.assert_array_equal(inside, m.stable[:, j])
        assert max(hi for _, hi in pieces) > 700.0


def test_d_decomposition_spot_check_flags_a_missed_crossing(monkeypatch):
    # defence in depth: if the pencil missed a crossing, a piece would hold an
    # unstable stretch; the spot check (eigenvalues at interior points) must
    # then mark the set NOT certified.  Simulated by a piece that runs past
    # path/human's boundary 0.1934 (radius 1.97 at k_d = 0.5).
    import analysis.stability as st
    import analysis.stability.continuous as st_continuous  # the D-decomposition's module

    monkeypatch.setattr(st_continuous, "_pieces_with_proofs",
                        lambda *a, **k: ([(0.0, 0.6)], []))
    with pytest.warns(StabilityWarning, match="NOT certified"):
        res = st.stable_intervals("k_d", "path", "human")
    assert not res.certified and "missed" in res.note


def test_c_tau_scan_has_no_degenerate_piece_at_its_end():
    # the crossing at c_tau = 1 - 1e-16 (a = 0, the open-loop integrator) is
    # the range end, not a break: one piece (c_tau*, 1), no (1, 1); reference:
    # T a (1 - c_tau)/(1 - 0.3) at the cubic's T a* (lifted path, perfect user)
    d = paper_design("path", "perfect")
    res = stable_intervals("c_tau", "path", "perfect", k_d=0.3)
    g = 0.3 / 0.7
    kd_star = _path_perfect_kd_star(2.0)
    Ta_star = (kd_star / (1 - kd_star)) * d["servo_period"] * d["c"] * 0.7 * 2.0 * d["error_scale"]
    c_tau_star = 1.0 - Ta_star / (d["servo_period"] * d["c"] * 2.0 * d["error_scale"] * g)
    assert len(res.intervals) == 1
    lo, hi = res.intervals[0]
    assert hi == 1.0 and lo == pytest.approx(c_tau_star, rel=1e-9)


def test_batch_closed_at_zero_agrees_with_eigenvalues_and_the_single_set():
    # the batch's pieces carry the same closed end at k_d = 0 as
    # stable_kd_intervals; reference: eigenvalues at k_d = 0 (path/human
    # radius 0.987 at any force: a = 0 there; path/perfect radius 1)
    from analysis import stable_kd_intervals_batch

    F = np.array([1.0, 2.0, 4.0])
    b = stable_kd_intervals_batch("path", "human", force=F)
    for i, f in enumerate(F):
        one = stable_kd_intervals("path", "human", force=float(f))
        assert bool(b.closed_at_zero[i]) == one.closed[0][0] is True
    np.testing.assert_allclose(b.upper_limit(0.0), [p[0][1] for p in b.intervals])
    bp = stable_kd_intervals_batch("path", "perfect", force=F)
    assert not bp.closed_at_zero.any() and np.all(np.isnan(bp.upper_limit(0.0)))
