"""Crossings of rank-m gain families at any size (analysis/rankm.py).

References: the Kronecker (Stephanos) quadratic eigenvalue problem of
analysis.loops.family_gain_intervals on small random families; scipy's own
Stein solver; and a closed form above 24 states: two channels coupled by a
rotation ``R(phi)`` through ``d`` ticks of delay, ``L = a R(phi) /
(z^d (z - 1))``, whose closed loop factors into ``z^d (z - 1) + k a e^{+-j
phi}``: a root crosses ``e^{jw}`` at ``k a = 2 sin(w/2)`` where ``(d + 1/2) w
= +-phi - 3 pi/2 (mod 2 pi)``, the smallest such ``k a`` ending the stable set.
"""

import math

import numpy as np
import pytest

from analysis.loops import family_gain_intervals
from analysis.mimo import mimo_gain_intervals
from analysis.rankm import _stein_solve, rank_m_crossings


def _coupled_delay(d, phi, a=1.0):
    # 1/(z^d (z - 1)) in controllable form (order d + 1), then R(phi) (x) it
    n = d + 1
    A1 = np.zeros((n, n))
    A1[0, 0] = 1.0                       # x0[k+1] = x0[k] + u[k-d] (delay line below)
    A1[0, n - 1] = 1.0 if d else 0.0
    for i in range(1, n - 1):
        A1[i + 1, i] = 1.0
    B1 = np.zeros((n, 1))
    C1 = np.zeros((1, n))
    C1[0, 0] = 1.0
    if d:
        B1[1, 0] = 1.0
    else:
        B1[0, 0] = 1.0
    R = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    return (np.kron(np.eye(2), A1), a * np.kron(R, B1), np.kron(np.eye(2), C1),
            np.zeros((2, 2)))


def _first_crossing(d, phi):
    best = math.inf
    for ph in (phi, -phi):
        for k in range(-3 * d - 5, 3 * d + 5):
            w = (ph - 1.5 * math.pi + 2 * math.pi * k) / (d + 0.5)
            if 0 < w < 2 * math.pi:
                best = min(best, 2 * math.sin(w / 2))
    return best


def test_the_delay_line_realisation():
    # the loop's transfer function is R(phi) / (z^d (z - 1)) (a = 1)
    A, B, C, _ = _coupled_delay(3, 0.3)
    z = 0.7 + 0.4j
    G = C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B)
    R = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
    np.testing.assert_allclose(G, R / (z ** 3 * (z - 1)), rtol=1e-12)


def test_stein_solver_against_scipy():
    from scipy.linalg import schur, solve_discrete_lyapunov

    rng = np.random.default_rng(3)
    P = rng.normal(size=(9, 9)) / 4.0
    Y = rng.normal(size=(2, 9, 9))
    T, Z = schur(P.astype(complex), output="complex")
    X = _stein_solve(T, Z, Y)
    for k in range(2):
        ref = solve_discrete_lyapunov(P, -Y[k])  # P X P^T - X + (-Y) = 0
        np.testing.assert_allclose(X[k].real, ref, rtol=1e-10, atol=1e-12)
        assert np.max(np.abs(X[k].imag)) < 1e-12


def test_crossings_contain_the_kronecker_ones_on_random_families():
    rng = np.random.default_rng(1)
    for _ in range(12):
        n, m = int(rng.integers(2, 10)), int(rng.integers(1, 4))
        A = 0.5 * rng.normal(size=(n, n))
        B, C = rng.normal(size=(n, m)), rng.normal(size=(m, n))
        cands, info = rank_m_crossings(A, B, C, (-5.0, 5.0))
        assert info["stein_residual"] < 1e-10
        ref = family_gain_intervals((A, -B @ C), bounds=(-5.0, 5.0))
        for e in {e for p in ref.intervals for e in p} - {-5.0, 5.0}:
            assert any(abs(e - c) <= 1e-6 * max(1.0, abs(e)) for c in cands), (n, m, e)
        st = mimo_gain_intervals((A, B, C, np.zeros((m, m))), bounds=(-5.0, 5.0),
                                 method="structured", n_freq=512)
        assert st.certified and len(st.intervals) == len(ref.intervals)
        for (a1, b1), (a2, b2) in zip(st.intervals, ref.intervals):
            assert a1 == pytest.approx(a2, abs=1e-9) and b1 == pytest.approx(b2, abs=1e-9)


@pytest.mark.parametrize("d, phi", [(20, 0.4), (30, 1.0)])
def test_above_24_states_against_the_closed_form(d, phi):
    L = _coupled_delay(d, phi)
    st = mimo_gain_intervals(L)  # 2 (d + 1) = 42, 62 states: the structured method
    assert st.method == "structured" and st.certified, st.note
    (lo, hi), = st.intervals
    assert lo < 1e-9  # the open loop's root at z = 1 (k = 0), to the 1e-10 margin
    assert hi == pytest.approx(_first_crossing(d, phi), rel=1e-9)
    assert "checked against the characteristic loci" in st.note


def test_a_missed_crossing_is_caught_by_the_loci_check(monkeypatch):
    # the check can fail: with the structured candidates withheld, the loci
    # find the crossing and the result is not certified
    import analysis.rankm as rankm

    monkeypatch.setattr(rankm, "rank_m_crossings", lambda *a, **k: (
        [], dict(g0=1.0, separation=1.0, stein_residual=0.0, size=0)))
    st = mimo_gain_intervals(_coupled_delay(20, 0.4), method="structured")
    assert not st.certified and st.note.startswith("NOT certified")
    assert st.intervals[0][1] == pytest.approx(_first_crossing(20, 0.4), rel=1e-9)
