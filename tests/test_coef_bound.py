"""The rounding bound of the lifted human loop's coefficients against exact arithmetic.

:func:`symbolic.plants._lifted_coefficients` returns the coefficients of the
frame-rate characteristic polynomial and a bound ``rel`` on the relative
rounding error of each (``(terms + N + 6) eps`` times the terms' magnitudes
over the coefficient), which every certificate of the maps takes on
(``analysis.spectral``: ``crel``).  Reference: the same sums of products
evaluated in exact rational arithmetic (:class:`fractions.Fraction`) from
the same floating-point inputs (``T a``, ``T h kappa``, the rotation factors
``kappa``) and the same integer tables (:func:`symbolic.plants._merged_tables`;
the formula itself is tested against ``det(zI - A)`` and sympy in
``test_plants_multirate.py``).  Here only the floating-point evaluation and
its bound are under test.
"""

from fractions import Fraction

import numpy as np
import pytest

import symbolic.plants as P
from models.params import paper_design


def _exact(st, Ta, Th, km, arm_T):
    """Exact coefficients (list of Fraction, highest power first) of one cell."""
    N, L = st.sensor_ticks, st.latency_frames
    dh, m, nt, n = st.human_delay_ticks, st.error_line, st.n_tick, st.n_states
    fl = st.frame_line
    ell = L * N if st.merged else 0
    exps = [nt, nt - 1, m - dh]
    gam = [Fraction(1), Fraction(-1), Fraction(float(Th))]
    if arm_T is not None:
        for j, g in enumerate(arm_T):
            exps.append(m - j)
            gam.append(Fraction(float(g)))
    km = [Fraction(float(k)) for k in np.ravel(km)]
    unit = all(k == 1 for k in km)
    p0_rows, q_rows = P._merged_tables(tuple(exps), N, nt, m - ell, unit)

    def mono(nv):
        out = Fraction(1)
        for t, k in enumerate(nv, start=2):
            out *= gam[t] ** k
        return out

    p0 = [Fraction(0)] * (n + 1)
    Q = [Fraction(0)] * (n + 1)
    for zexp, nn, _, v in p0_rows:
        p0[n - (zexp + fl)] += v * mono(nn)
    for zexp, nn, i, v in q_rows:
        Q[n - zexp] += v * mono(nn) * (1 if i is None else km[i])
    Ta = Fraction(float(Ta))
    coef = [a + Ta * b for a, b in zip(p0, Q)]
    coef[0] = Fraction(1)
    return coef


def _captured(task, rng, cells, **over):
    """Random cells of a task's human loop; the inputs and outputs of every
    _lifted_coefficients call (one per call: the cells broadcast)."""
    calls = []
    real = P._lifted_coefficients

    def spy(st, Ta, Th, km, arm_T, shape, **kw):
        out = real(st, Ta, Th, km, arm_T, shape, **kw)
        calls.append((st, Ta, Th, km, arm_T, shape, out))
        return out

    p = dict(paper_design(task, "human"), **over)
    p["k_d"] = rng.uniform(0.01, 0.9, cells)
    p["force"] = p["force"] * rng.uniform(0.2, 3.0, cells)
    p["human_gain"] = p["human_gain"] * rng.uniform(0.5, 2.0, cells)
    P._lifted_coefficients = spy
    try:
        P._structure_coefficients(task, "human", bound=True, **p)
    finally:
        P._lifted_coefficients = real
    return calls


@pytest.mark.parametrize("task,over", [
    ("path", {}),                                              # the paper's N = 10
    ("rcm", {"sensor_period": 3 / 300, "sensor_latency": 3 / 300}),   # N = 3
    ("path", {"sensor_period": 4 / 300, "sensor_latency": 4 / 300, "human_delay": 0.05}),
])
def test_lifted_bound_holds_against_exact_arithmetic(task, over):
    rng = np.random.default_rng(len(task) + len(over))
    calls = _captured(task, rng, 20, **over)
    assert calls
    checked = tight = 0
    for st, Ta, Th, km, arm_T, shape, (coef, rel) in calls:
        Ta_b = np.broadcast_to(Ta, shape)
        Th_b = np.broadcast_to(Th, shape)
        km_b = np.broadcast_to(km, shape + np.shape(km)[-1:])
        for idx in np.ndindex(shape):
            ex = _exact(st, Ta_b[idx], Th_b[idx], km_b[idx], arm_T)
            for j, e in enumerate(ex):
                c, r = float(coef[idx + (j,)]), float(rel[idx + (j,)])
                if c == 0.0 and r == 0.0:  # an exact zero of the structure
                    assert e == 0
                    continue
                assert np.isfinite(r)
                err = abs(Fraction(c) - e)
                assert err <= Fraction(r) * abs(Fraction(c)), (j, c, float(e), r)
                checked += 1
                tight += r < 1e-12
    # the bound is not vacuous: below 1e-12 for most coefficients (a
    # coefficient that nearly cancels, one per cell of the cone's N = 3 loop,
    # has a larger one, which the certificates then take on)
    assert checked > 100 and tight > 0.8 * checked


@pytest.mark.parametrize("task,over", [
    ("path", {}),                                              # the README map's loop
    ("rcm", {"sensor_period": 3 / 300, "sensor_latency": 3 / 300}),   # kappa per force
])
def test_narrow_max_bound_holds_against_exact_arithmetic(task, over):
    """The maps' call (``narrow=True, bound="max"``, a force x k_d grid with
    its k_d = 0 row, the human terms one value or one per force): the
    values equal the dense closed form's bitwise (sign of zero included), and
    its one bound covers every cell's rounding against exact arithmetic and
    is not below the per-cell bound's largest value (nor far above it)."""
    p = dict(paper_design(task, "human"), **over)
    p["force"] = p["force"] * np.linspace(0.3, 3.0, 5)[None, :]
    p["k_d"] = np.linspace(0.0, 0.6, 4)[:, None]  # T a = 0 on the first row
    calls = []
    real = P._lifted_coefficients

    def spy(st, Ta, Th, km, arm_T, shape, **kw):
        out = real(st, Ta, Th, km, arm_T, shape, **kw)
        calls.append((st, Ta, Th, km, arm_T, shape))
        return out

    P._lifted_coefficients = spy
    try:
        (cols, vals, width), rmax = P._structure_coefficients(
            task, "human", narrow=True, bound="max", **p)
    finally:
        P._lifted_coefficients = real
    coef, rel = P._structure_coefficients(task, "human", bound=True, **p)
    assert rmax.ndim == 0 and width == coef.shape[-1]
    dense = np.zeros(coef.shape)
    dense[..., cols] = vals
    assert np.array_equal(dense.view(np.int64), coef.view(np.int64))
    assert float(rel.max()) <= float(rmax) <= float(rel.max()) * (1 + 1e-13)
    (st, Ta, Th, km, arm_T, shape), = calls
    Ta_b, Th_b = np.broadcast_to(Ta, shape), np.broadcast_to(Th, shape)
    km_b = np.broadcast_to(km, shape + np.shape(km)[-1:])
    checked = 0
    for idx in np.ndindex(shape):
        ex = _exact(st, Ta_b[idx], Th_b[idx], km_b[idx], arm_T)
        for j, e in enumerate(ex):
            c = float(coef[idx + (j,)])
            assert abs(Fraction(c) - e) <= Fraction(float(rmax)) * abs(Fraction(c)), (j, c)
            checked += 1
    assert checked == coef.size
