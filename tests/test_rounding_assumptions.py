"""Two rounding assumptions behind certified results, made exact or checked (audit15).

1. ``symbolic.plant_lifted._lifted_tables``: the lifted polynomial's integer
   tables are now exact (the dynamic programming in ``Z[x]/(x^N - 1)``, each
   entry reduced modulo the cyclotomic polynomial ``Phi_N`` and proved a
   rational integer).  References: sympy's ``cyclotomic_poly``; the former
   complex floating-point DP (copied below) on every configuration the
   package and its tests use (logged from the README main job and 35 test
   files, 100 configurations, ``N <= 10``); closed forms (multinomial
   coefficients; ``prod_{k=1}^{N-1} (b + a omega^k) = sum_j (-1)^j a^j
   b^{N-1-j}``); exact integer resultants ``Res_x(x^N - 1, chi(x w)) =
   prod_k chi(omega^k w)`` (sympy) at random integer points.  The former DP
   raises from ``N = 42`` on, and returns wrong integers without raising
   above ``2^53`` (tested: off by 4 at ``N = 40``).
2. ``analysis.robust_inner._cell_parts``: the zonotope evaluation's rounding
   allowance ``rnd`` rests on numpy's complex ``exp`` being within ``L = 8``
   ulp per part: measured here with the same numpy calls on the grids and
   ``k`` ranges the code uses against mpmath at 50 digits (a platform whose
   ``exp`` is worse fails), with the derivation's other inputs (the grid
   values' total error, the rows' frequency coverage against exact
   rationals) and the allowance against the derivation's sum.
"""

import math
import random
from fractions import Fraction

import mpmath
import numpy as np
import pytest
import sympy

from analysis import robust_inner as ri
from symbolic import plant_lifted as pl

L_ULP = 8                       # the assumption stated in robust_inner._cell_parts
U = 2.0 ** -53


# --------------------------------------------------------------------------
# 1. the lifted tables


def _float_product(chi_exps, N):
    """The product's table ``E`` by the former (before audit15) complex
    floating-point DP of ``_lifted_tables``, verbatim: the part audit15
    replaced by :func:`symbolic.plant_lifted._product_table`."""
    T = len(chi_exps)
    w = np.exp(2j * np.pi * np.arange(N) / N)
    states = {(0,) * T: 1.0 + 0j}
    for k in range(1, N):
        new = {}
        for n, C in states.items():
            for t, e in enumerate(chi_exps):
                m = n[:t] + (n[t] + 1,) + n[t + 1:]
                new[m] = new.get(m, 0j) + C * w[(k * e) % N]
        states = new

    def integer(C):
        v = round(C.real)
        if abs(C - v) > 1e-6 * max(1.0, abs(C)):
            raise AssertionError(f"lifted table entry {C} is not an integer")
        return int(v)

    return {n: integer(C) for n, C in states.items()}


def _float_tables(chi_exps, N, nt, r):
    """The former ``_lifted_tables``: its float product, then the rows
    (``plant_lifted._table_rows``, the step audit15 left as it was): the
    reference on the package's configurations, and the code shown wrong
    below."""
    return pl._table_rows(_float_product(chi_exps, N), chi_exps, N, nt, r)


#: ``(chi_exps, N, nt, r)`` of every ``_lifted_tables`` call made by the
#: README main job and by tests/test_plants*, test_coef_bound, test_robust*,
#: test_boxdesign, test_boxmap, test_box_cli, test_popstab, test_fastpath,
#: test_dominant_route, test_kernel_paths, test_stability*, test_map_verdicts,
#: test_design, test_rotation_rounding, test_passivity, test_curvature,
#: test_bench, test_coupled*, test_gainmap, test_gate, test_kyp, test_lmi,
#: test_robust_ctrl (logged at audit15, 12:20 UTC; slow tests included in
#: the second half of the list).
PACKAGE_CONFIGS = (
    ((3, 2, 0), 2, 3, 1), ((6, 5, 0), 2, 6, 3), ((7, 6, 0), 2, 7, 1),
    ((39, 38, 0), 2, 39, 32), ((39, 38, 0), 2, 39, 35), ((48, 47, 0), 2, 48, 40),
    ((19, 18, 0, 16, 15, 14), 2, 19, 12), ((2, 1, 0), 3, 2, 1), ((3, 2, 0), 3, 3, 2),
    ((6, 5, 0), 3, 6, 4), ((11, 10, 0), 3, 11, 6), ((22, 21, 0), 3, 22, 15),
    ((45, 44, 0), 3, 45, 43), ((47, 46, 0), 3, 47, 42), ((12, 11, 0, 10, 9, 8), 3, 12, 10),
    ((18, 17, 0, 14, 13, 12), 3, 18, 8), ((1, 0, 0), 4, 1, 0), ((4, 3, 0), 4, 4, 0),
    ((14, 13, 0), 4, 14, 9), ((17, 16, 0), 4, 17, 11), ((26, 25, 0), 4, 26, 14),
    ((47, 46, 0), 4, 47, 38), ((43, 42, 0, 39, 38, 37), 4, 43, 39),
    ((50, 49, 0, 47, 46, 45), 4, 50, 43), ((4, 3, 0), 5, 4, 1), ((20, 19, 0), 5, 20, 2),
    ((11, 10, 0), 6, 11, 1), ((13, 12, 0), 6, 13, 0), ((43, 42, 0), 6, 43, 40),
    ((49, 48, 0), 7, 49, 33), ((4, 3, 1, 2, 1, 0), 7, 4, 2), ((35, 34, 0), 8, 35, 17),
    ((1, 0, 0), 9, 1, 0), ((18, 17, 0), 9, 18, 14), ((41, 40, 0), 9, 41, 37),
    ((2, 1, 0), 10, 2, 0), ((4, 3, 0), 10, 4, 1), ((5, 4, 0), 10, 5, 3),
    ((8, 7, 0), 10, 8, 5), ((12, 11, 0), 10, 12, 0), ((32, 31, 0), 10, 32, 20),
    ((33, 32, 0), 10, 33, 21), ((34, 33, 0), 10, 34, 22), ((35, 34, 0), 10, 35, 23),
    ((36, 35, 0), 10, 36, 24), ((37, 36, 0), 10, 37, 13), ((37, 36, 0), 10, 37, 25),
    ((38, 37, 0), 10, 38, 26), ((39, 38, 0), 10, 39, 27), ((40, 39, 0), 10, 40, 28),
    ((41, 40, 0), 10, 41, 29), ((42, 41, 0), 10, 42, 30), ((43, 42, 0), 10, 43, 31),
    ((44, 43, 0), 10, 44, 32), ((45, 44, 0), 10, 45, 33), ((46, 45, 0), 10, 46, 34),
    ((47, 46, 0), 10, 47, 5), ((47, 46, 0), 10, 47, 15), ((47, 46, 0), 10, 47, 25),
    ((47, 46, 0), 10, 47, 35), ((47, 46, 0), 10, 47, 45), ((48, 47, 0), 10, 48, 36),
    ((49, 48, 0), 10, 49, 37), ((50, 49, 0), 10, 50, 38), ((51, 50, 0), 10, 51, 39),
    ((52, 51, 0), 10, 52, 40), ((53, 52, 0), 10, 53, 41), ((54, 53, 0), 10, 54, 42),
    ((55, 54, 0), 10, 55, 43), ((56, 55, 0), 10, 56, 44), ((57, 56, 0), 10, 57, 45),
    ((58, 57, 0), 10, 58, 46), ((59, 58, 0), 10, 59, 47), ((60, 59, 0), 10, 60, 48),
    ((61, 60, 0), 10, 61, 49), ((62, 61, 0), 10, 62, 50), ((63, 62, 0), 10, 63, 51),
    ((64, 63, 0), 10, 64, 52), ((65, 64, 0), 10, 65, 53), ((66, 65, 0), 10, 66, 54),
    ((67, 66, 0), 10, 67, 55), ((68, 67, 0), 10, 68, 56), ((69, 68, 0), 10, 69, 57),
    ((70, 69, 0), 10, 70, 58), ((71, 70, 0), 10, 71, 59), ((72, 71, 0), 10, 72, 60),
    ((73, 72, 0), 10, 73, 61), ((74, 73, 0), 10, 74, 62), ((75, 74, 0), 10, 75, 63),
    ((76, 75, 0), 10, 76, 64), ((77, 76, 0), 10, 77, 65), ((4, 3, 2, 2, 1, 0), 10, 4, 2),
    ((15, 14, 0, 12, 11, 10), 10, 15, 2), ((28, 27, 0, 24, 23, 22), 10, 28, 14),
    ((40, 39, 0, 37, 36, 35), 10, 40, 17), ((43, 42, 0, 40, 39, 38), 10, 43, 20),
    ((46, 45, 0, 42, 41, 40), 10, 46, 22), ((46, 45, 0, 44, 43, 42), 10, 46, 34),
    ((47, 46, 0, 45, 44, 43), 10, 47, 35), ((51, 50, 0, 48, 47, 46), 10, 51, 28),

)


def test_package_configurations_equal_the_float_tables():
    # the exact tables are the former float ones (whose check held there) on
    # every configuration the package and its tests use
    assert len(PACKAGE_CONFIGS) == 100
    for cfg in PACKAGE_CONFIGS:
        assert pl._lifted_tables.__wrapped__(*cfg) == _float_tables(*cfg), cfg


def test_cyclotomic_polynomials_against_sympy():
    x = sympy.symbols("x")
    for N in range(1, 61):
        ref = [int(c) for c in reversed(sympy.Poly(sympy.cyclotomic_poly(N, x), x).all_coeffs())]
        assert list(pl._cyclotomic(N)) == ref, N
    # x^j mod Phi_N against sympy's polynomial remainder
    for N in (12, 30, 45):
        phi = sympy.Poly(sympy.cyclotomic_poly(N, x), x)
        for j, row in enumerate(pl._reduction(N)):
            rem = sympy.Poly(x ** j, x).rem(phi)
            ref = [int(c) for c in reversed(rem.all_coeffs())]
            assert list(row) == ref + [0] * (len(row) - len(ref)), (N, j)


@pytest.mark.parametrize("N", [42, 45])
def test_two_residue_closed_form_where_the_float_dp_raised(N):
    # chi = g0 w + g1 + g2: prod_{k=1}^{N-1} (g0 omega^k w + b) with b = g1 + g2
    # is sum_j (-1)^j (g0 w)^j b^{N-1-j} (the e_j of omega, .., omega^{N-1}
    # are (-1)^j), so C_(j, n1, n2) = (-1)^j binom(N-1-j, n1)
    exps = (1, 0, 0)
    with pytest.raises(AssertionError):  # a wrong entry, or a p0 term off w^N
        _float_tables(exps, N, 1, 0)
    E = pl._product_table(exps, N)
    assert len(E) == math.comb(N + 1, 2)
    for (j, n1, n2), c in E.items():
        assert c == (-1) ** j * math.comb(N - 1 - j, n1), (j, n1, n2)


def test_float_dp_returned_wrong_integers_above_2_53():
    # every exponent a multiple of N: every factor omega^{k e} is 1 and
    # C_n is the multinomial coefficient, above 2^53 for N = 40; the float
    # sums rounded there while the relative check 1e-6 |C| still passed
    # (this test fails on the code before audit15: 33 wrong q weights)
    N = 40
    exps = (0, N, 2 * N)
    ref = {(a, b, N - 1 - a - b): math.factorial(N - 1) // (
        math.factorial(a) * math.factorial(b) * math.factorial(N - 1 - a - b))
        for a in range(N) for b in range(N - a)}
    assert max(ref.values()) > 2 ** 53
    new = pl._lifted_tables.__wrapped__(exps, N, 0, 0)
    q = [row for row in new[1]]
    assert len(q) == len(ref) and all(v == ref[nn] for _, nn, _, v in q)  # sign +1
    old = _float_tables(exps, N, 0, 0)     # no error raised
    o = {row[:3]: row[3] for row in old[0] + old[1]}
    n = {row[:3]: row[3] for row in new[0] + new[1]}
    assert o.keys() == n.keys()
    wrong = {key: (o[key], n[key]) for key in n if o[key] != n[key]}
    assert len(wrong) == 33
    assert max(abs(a - b) for a, b in wrong.values()) >= 4
    assert pl._product_table(exps, N) == ref


@pytest.mark.parametrize("exps, N", [((3, 2, 1), 45), ((5, 4, 0, 3, 2, 1), 12)])
def test_tables_against_exact_resultants(exps, N):
    # E(gamma, w) = prod_{k=1}^{N-1} chi(omega^k w) = Res_x(x^N - 1, chi(x w))
    # / chi(w) (x^N - 1 monic, its roots the omega^k), exact integers, at
    # random integer points: the table's polynomial must match at each
    x = sympy.symbols("x")
    if N >= 45:
        with pytest.raises(AssertionError):
            _float_tables(exps, N, exps[0], 0)
    # p0(z) = (-1)^{(N-1) nt} prod_{k=0}^{N-1} chi(omega^k w), z = w^N, from
    # the tables' p0 rows (the code before audit15 raised here)
    p0_rows, _ = pl._lifted_tables.__wrapped__(exps, N, exps[0], 0)
    sign = -1 if ((N - 1) * exps[0]) % 2 else 1
    E = pl._product_table(exps, N)
    rng = random.Random(15)
    for _ in range(2):
        g = [rng.randint(-10 ** 6, 10 ** 6) or 1 for _ in exps]
        w = rng.randint(2, 50)
        f = sum(gi * w ** e * x ** e for gi, e in zip(g, exps))
        chi_w = sum(gi * w ** e for gi, e in zip(g, exps))
        assert chi_w != 0
        res = int(sympy.resultant(x ** N - 1, f, x))
        assert res % chi_w == 0
        ref = res // chi_w
        val = sum(c * math.prod(gi ** ni for gi, ni in zip(g, n))
                  * w ** sum(ni * e for ni, e in zip(n, exps)) for n, c in E.items())
        assert val == ref
        p0 = sum(v * math.prod(gi ** ni for gi, ni in zip(g, n)) * w ** (N * z)
                 for z, n, _, v in p0_rows)
        assert p0 == sign * res


# --------------------------------------------------------------------------
# 2. the zonotope evaluation's grid values


def _ulp(x):
    """glibc's ulp: of the correctly rounded value (an mpf), a double."""
    return float(np.spacing(abs(float(x))))


def _code_rows(rng, count, levels=ri._INNER_LEVELS):
    """Row centres and radii as _inner forms them: the initial grid, then
    random halvings ``w +- rw/2`` (float arithmetic, as the code), with the
    exact rational centres of the same halvings beside them."""
    W = ri._W0
    rw0 = 0.5 * math.pi / W
    wg = (np.arange(W) + 0.5) * 2 * rw0
    out = []
    for _ in range(count):
        i = int(rng.integers(W))
        w, rw = np.array([wg[i]]), np.array([rw0])
        wx, rwx = Fraction(2 * i + 1) * Fraction(rw0), Fraction(rw0)
        for _ in range(int(rng.integers(1, levels + 1))):
            h = 0.5 * rw
            s = 1 if rng.random() < 0.5 else -1
            w = np.concatenate([w - h, w + h])[[0 if s < 0 else 1]]
            rw = h
            rwx /= 2
            wx += s * rwx
        out.append((float(w[0]), float(rw[0]), wx, rwx))
    return out


def test_grid_values_within_the_assumed_ulps():
    # the same numpy calls on the same arguments: the level-0 grid
    # (_grid_mid, k < 48) and refined rows' np.exp(1j * np.outer(w, k)) for
    # k up to 600 (MAX_LOOP_ORDER); real and imaginary parts against mpmath
    # at 50 digits, in glibc's ulps; and the total error against e^{jkw} at
    # the float row centre w (item 1 of the derivation)
    mp = mpmath.mp
    rng = np.random.default_rng(15)
    samples = []
    W, K = ri._W0, 48
    E0 = ri._grid_mid(W, K)
    w0 = (np.arange(W) + 0.5) * math.pi / W
    y0 = np.outer(w0, np.arange(K))
    samples += [(float(w0[i]), k, y0[i, k], E0[i, k]) for i in range(W) for k in range(K)]
    rows = _code_rows(rng, 20)
    w = np.array([r[0] for r in rows])
    k = np.unique(np.concatenate([np.arange(1, 8), rng.integers(8, 601, 25), [600]])).astype(float)
    y = np.outer(w, k)
    E = np.exp(1j * y)
    samples += [(float(w[i]), int(k[j]), y[i, j], E[i, j])
                for i in range(w.size) for j in range(k.size)]
    worst = worst_total = 0.0
    with mp.workdps(50):
        for wi, ki, yi, Ei in samples:
            c, s = mpmath.cos(mpmath.mpf(float(yi))), mpmath.sin(mpmath.mpf(float(yi)))
            worst = max(worst, float(abs(Ei.real - c)) / _ulp(c),
                        float(abs(Ei.imag - s)) / _ulp(s))
            x = ki * mpmath.mpf(wi)                     # exact k w
            err = abs(mpmath.mpc(Ei.real, Ei.imag) - mpmath.expj(x))
            worst_total = max(worst_total, float(err) / ((math.sqrt(2) * L_ULP + 4 * ki) * U))
    assert len(samples) > 6700
    print(f"grid values: worst {worst} ulp, total error {worst_total} of the item-1 bound")
    assert worst <= L_ULP, f"numpy's complex exp is {worst} ulp off here (assumed <= {L_ULP})"
    assert worst_total <= 1.0
    # (measured at audit15: worst 1.0 ulp; glibc 2.36)
    assert worst > 0   # the measure measures something (not every value exact)


def test_rows_cover_the_frequencies_within_82_ulp():
    # item 6: every float row centre after up to 24 halvings lies within
    # 25 * 3.2 u of the exact centre of the same halvings (so the rows'
    # union leaves gaps below that), and pi - fl(pi) < 1.2 u
    rng = np.random.default_rng(150)
    worst = 0.0
    for w, rw, wx, rwx in _code_rows(rng, 400):
        assert Fraction(rw) == rwx       # the radii are exact (halvings)
        worst = max(worst, abs(float(Fraction(w) - wx)) / U)
    assert worst <= 25 * 3.2
    assert worst > 0   # the halvings do round
    with mpmath.workdps(50):
        assert float(mpmath.pi - mpmath.mpf(math.pi)) < 1.2 * U


def _need(m, d, L=L_ULP):
    """The derivation's sum (robust_inner._cell_parts, items 1-6) in units of
    ``u S`` for ``k_max = m``, ``K = m + 1``, ``d`` axes."""
    K = m + 1
    return (math.sqrt(2) * L + 4 * m                        # 1
            + 2.9 * K                                       # 2
            + 3                                             # 3
            + 0.013 * m * (math.sqrt(2) * L + 7 * m + 6)    # 4
            + (64 + 2 * d) * (1 + 0.013 * m + 0.0002 * m * m) + 32 + d   # 5
            + 82 * m)                                       # 6


@pytest.mark.parametrize("K", [2, 3, 5, 11, 48, 120, 601])
def test_allowance_covers_the_derivation(K):
    # the code's rnd (1 + |g|) against the derivation's sum at gains 0, 1, 50
    # (a two-term family, d = 1, T_0 and T_1, unequal a and b magnitudes; rnd
    # does not depend on d), for the axes the docstring states: d <= 8 at
    # m = 1, d <= 90 from m = 2
    rng = np.random.default_rng(K)
    Ta = rng.normal(size=(1, 2, K)) * 3.0
    Tb = rng.normal(size=(1, 2, K)) * 0.01
    ea = eb = np.zeros((1, 1))
    k = np.arange(K, dtype=float)
    cp = ri._cell_parts(Ta, Tb, ea, eb, 1, k)
    m = K - 1
    dmax = 8 if m == 1 else 90
    for g in (0.0, 1.0, 50.0):
        S = np.abs(Ta).sum() + g * np.abs(Tb).sum()
        assert cp["rnd"][0] * (1 + g) >= _need(m, dmax) * U * S, (K, g)
    # the closed form the docstring gives is above the sum
    for d in (0, 4, dmax):
        assert 117 + 3 * d + (90 + 0.03 * d) * m + (0.11 + 0.0004 * d) * m * m >= _need(m, d)
    # the margins it states, and the L it allows at m = 1, d = 4
    assert 256 / _need(1, 8) > 1.12 and 1024 / _need(3, 4) > 2.5
    assert 256 >= _need(1, 4, L=35) and 256 < _need(1, 4, L=40)


def test_evaluation_within_items_1_and_2():
    # the code's evaluation (einsum of the grid values with the terms, as in
    # _inner) of cancelling coefficients (+-1e6 and +-1 mixed) against the
    # same sums at 50 digits: within (sqrt(2) L + 4 m + 2.9 K) u S, far
    # inside rnd
    rng = np.random.default_rng(1515)
    K = 48
    A = rng.choice([-1.0, 1.0], size=(2, 3, K)) * rng.choice([1e6, 1.0, 1e-3], size=(2, 3, K))
    rows = _code_rows(rng, 6)
    w = np.array([r[0] for r in rows] + list((np.arange(0, ri._W0, 37) + 0.5) * math.pi / ri._W0))
    E0 = np.exp(1j * np.outer(w, np.arange(K)))
    F = np.einsum("wk,csk->cws", E0, A)
    budget = (math.sqrt(2) * L_ULP + 4 * (K - 1) + 2.9 * K) * U
    with mpmath.workdps(50):
        for c in range(2):
            for s in range(3):
                S = float(np.abs(A[c, s]).sum())
                for i, wi in enumerate(w):
                    ref = mpmath.fsum(mpmath.mpf(float(A[c, s, kk])) * mpmath.expj(kk * mpmath.mpf(float(wi)))
                                      for kk in range(K))
                    err = abs(mpmath.mpc(F[c, i, s].real, F[c, i, s].imag) - ref)
                    assert float(err) <= budget * S


def test_cell_parts_refuses_what_the_allowance_does_not_cover():
    # outside the derivation (K = 1; d > 8 at K = 2; d > 90) _cell_parts
    # raises NoFamily, which robust.py and coupled_box.py turn into a method
    # that certifies nothing; at the edges it derives, it evaluates
    from analysis.robust_family import NoFamily

    for K, d, ok in ((1, 1, False), (2, 8, True), (2, 9, False), (3, 90, True),
                     (3, 91, False), (48, 90, True)):
        assert ri._allowance_derived(K, d) is ok, (K, d)
    for K, d in ((1, 1), (2, 9)):
        Ta = np.ones((1, d + 1, K))   # total degree <= 1 in d axes: d + 1 terms
        with pytest.raises(NoFamily, match=f"K={K}, d={d}"):
            ri._cell_parts(Ta, Ta, np.zeros((1, K)), np.zeros((1, K)), d, np.arange(K, dtype=float))
    Ta = np.ones((1, 9, 2))
    cp = ri._cell_parts(Ta, Ta, np.zeros((1, 2)), np.zeros((1, 2)), 8, np.arange(2.0))
    assert cp["rnd"].shape == (1,)


def test_family_outside_the_derived_allowance_is_refused(monkeypatch):
    # robust_bnb.family checks the derived range once it knows K and d, so
    # the callers that go straight to _cell_parts (robust_rotation's margin
    # cells) never see such a family: with the range pretended empty the
    # pure-mass tick loop's family (test_robust_rotation) is refused by name
    from _families import pure_mass_tick_family

    from analysis import robust_bnb
    from analysis.robust_family import NoFamily

    d, box, fam = pure_mass_tick_family()
    assert ri._allowance_derived(len(fam.k), fam.d)
    assert ri._allowance_derived(len(fam.k), fam.d, fam.Ca.shape[0])
    monkeypatch.setattr(ri, "_allowance_derived", lambda K, d, n_alpha=None: False)
    with pytest.raises(NoFamily, match=f"K={len(fam.k)}, d=1, {fam.Ca.shape[0]} Chebyshev"):
        robust_bnb.family("path", "human", d, ("arm_mass",), box)
    # the term count is passed: a range that refuses only by it refuses too
    monkeypatch.setattr(ri, "_allowance_derived", lambda K, d, n_alpha=None: n_alpha is None)
    with pytest.raises(NoFamily, match="Chebyshev terms"):
        robust_bnb.family("path", "human", d, ("arm_mass",), box)
