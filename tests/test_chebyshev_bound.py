"""The closed-form Chebyshev route's error bound (analysis.robust_family, audit14).

References independent of the code under test: mpmath at 50 digits (the
exact Chebyshev coefficients of the given float values, the exact values of
known polynomials at the exact scaled operators, the Lagrange basis at the
exact nodes) and the closed form of the first-kind Lebesgue constant.

The adversarial families are synthetic subclasses of ``_Family`` whose node
values are known polynomials evaluated at 50 digits and rounded to nearest
(the values' own bound ``2^-52 |v|``): large dynamic range (1e-8 .. 1e6),
near-cancelling values (``((x - 0.999) / 2)^N``), narrow boxes far from 0
(the nodes' rounding in the physical units then dominates the bound, which
is attained there within a factor 10: a ten times smaller bound fails).
"""

import math
import types

import mpmath
import numpy as np
import pytest

from analysis import robust_family as rf

mp = mpmath.mp


def _cheb_T(n, x):
    """T_n(x) in mpmath (three-term recurrence at the working precision)."""
    if n == 0:
        return mpmath.mpf(1)
    t0, t1 = mpmath.mpf(1), x
    for _ in range(n - 1):
        t0, t1 = t1, 2 * x * t1 - t0
    return t1


def _cheb_all(n1, x):
    """[T_0(x), ..., T_{n1-1}(x)] in mpmath."""
    out = [mpmath.mpf(1), x][:n1]
    while len(out) < n1:
        out.append(2 * x * out[-1] - out[-2])
    return out


def _cols(N, d):
    """Three test coefficients of total degree <= N in d scaled variables."""
    def f(u):
        x = sum(u) / d
        return [_cheb_T(N, x),                                  # tight: |f'| large at the ends
                mpmath.mpf("1e-8") * _cheb_T(max(N - 1, 0), u[0]) * (u[-1] if d > 1 else 1),
                mpmath.mpf("1e6") * ((x - mpmath.mpf("0.999")) / 2) ** N]   # near-cancelling
    return f


class _Synth(rf._Family):
    """A family whose node values are ``f`` at the exact scaled operators,
    computed at 50 digits and rounded to nearest (``b = 0``)."""

    source = "test"

    def __init__(self, N, box, f):
        self._N, self._f = N, f
        super().__init__("path", "human", {}, tuple(box), box)

    def _structure(self):
        return types.SimpleNamespace(sensor_ticks=self._N)

    def _check(self):
        pass

    def exact_u(self, i, q):
        lo, hi = (mpmath.mpf(v) for v in self.box[self.axes[i]])
        return (2 * mpmath.mpf(float(q)) - lo - hi) / (hi - lo)

    def _node_values(self, ops):
        grids = [np.asarray(ops[a], dtype=float) for a in self.axes]
        shape = grids[0].shape
        vals = []
        with mpmath.workdps(50):
            for idx in np.ndindex(*shape):
                u = [self.exact_u(i, g[idx]) for i, g in enumerate(grids)]
                vals.append([float(v) for v in self._f(u)])
        a = np.array(vals).reshape(shape + (-1,))
        e = np.abs(a) * 2.0 ** -52 + 1e-300
        return a, np.zeros_like(a), e, np.zeros_like(e)


def _family_value(fam, u):
    """``sum_alpha Ca_alpha T_alpha(u)`` at an exact point (mpmath)."""
    deg = rf._simplex(fam.n1, fam.d)["deg"]
    out = [mpmath.mpf(0)] * fam.Ca.shape[1]
    Ts = [_cheb_all(fam.n1, ui) for ui in u]
    for row, al in zip(fam.Ca, deg):
        w = mpmath.mpf(1)
        for i, n in enumerate(al):
            w *= Ts[i][n]
        for k, c in enumerate(row):
            out[k] += w * mpmath.mpf(float(c))
    return out


def _worst_error(fam, f, points):
    """Largest |f(u) - family(u)| per column over exact points ``u``."""
    worst = np.zeros(fam.Ca.shape[1])
    with mpmath.workdps(50):
        for u in points:
            ref, mine = f(u), _family_value(fam, u)
            worst = np.maximum(worst, [float(abs(r - m)) for r, m in zip(ref, mine)])
    return worst


def _exact_nodes(n1):
    with mpmath.workdps(50):
        return [mpmath.cos(mpmath.pi * (2 * j + 1) / (2 * n1)) for j in range(n1)]


# --------------------------------------------------------------------------
# the Lebesgue constant
# --------------------------------------------------------------------------
#: Lebesgue constants of 1 .. 11 first-kind Chebyshev nodes as published (J.
#: Burkardt, LEBESGUE library, lebesgue_prb_output.txt, 2014, 6 digits).
_PUBLISHED = (1.0, 1.41421, 1.66667, 1.84776, 1.98885, 2.1044, 2.20221, 2.28702,
              2.36186, 2.42883, 2.48943)


def test_lebesgue_bound_holds_for_every_grid_size_up_to_60():
    # Lambda_n1 for the n1 zeros of T_n1: the Lebesgue function's value at
    # x = 1 from the Lagrange basis at the exact nodes (30 digits) equals the
    # closed form (1/n1) sum_k cot((2k + 1) pi / (4 n1)) (Brutman 1978), and
    # a fine grid of [-1, 1] finds nothing above it (the maximum is at the
    # ends) and the published values agree; it lies below rf._lebesgue(n1) = (2/pi) log(n1) + 1 (Rivlin) for
    # every n1 = 1 .. 60, within 0.04 of it for large n1 (the asymptote
    # (2/pi)(log n + gamma + log(8/pi)) = (2/pi) log n + 0.9625); the same
    # with log(n1 - 1), an index shifted by one, fails at n1 = 2
    xs = np.concatenate([np.linspace(-1, 1, 2001), [1.0, -1.0]])
    for n1 in range(1, 61):
        with mpmath.workdps(30):
            x = _exact_nodes(n1)
            one = mpmath.mpf(1)
            at1 = mpmath.fsum(abs(mpmath.fprod((one - x[i]) / (x[j] - x[i])
                                               for i in range(n1) if i != j))
                              for j in range(n1))
            closed = mpmath.fsum(mpmath.cot((2 * k + 1) * mpmath.pi / (4 * n1))
                                 for k in range(n1)) / n1
            assert abs(at1 - closed) < mpmath.mpf(10) ** -25
        # the Lebesgue function on a grid (barycentric weights of the
        # first-kind nodes: (-1)^j sin(theta_j)), away from the nodes
        xn = np.array([float(v) for v in x])
        wgt = (-1.0) ** np.arange(n1) * np.sin((np.arange(n1) + 0.5) * math.pi / n1)
        diff = xs[:, None] - xn[None]
        ok = np.all(np.abs(diff) > 1e-9, axis=1)
        q = wgt[None] / diff[ok]
        leb = np.abs(q).sum(axis=1) / np.abs(q.sum(axis=1))
        assert leb.max() <= float(at1) * (1 + 1e-9)
        if n1 <= len(_PUBLISHED):
            assert float(at1) == pytest.approx(_PUBLISHED[n1 - 1], abs=6e-6)
        bound = rf._lebesgue(n1)
        assert float(at1) <= bound
        if n1 >= 20:
            assert bound - float(at1) < 0.04
    assert not (math.sqrt(2.0) <= 2 / math.pi * math.log(1) + 1)   # n1 = 2, shifted index


# --------------------------------------------------------------------------
# the DCT by explicit products
# --------------------------------------------------------------------------
@pytest.mark.parametrize("n1,d", [(1, 1), (2, 1), (11, 1), (61, 1), (11, 2), (5, 3), (3, 4)])
def test_dct_bound_contains_the_exact_coefficients_of_the_values(n1, d):
    # large dynamic range and cancelling values: the exact Chebyshev
    # coefficients of the float values (50 digits, the exact cosines)
    # within the bound, and the computed ones equal to scipy's DCT to 1e-12
    from scipy.fft import dctn

    rng = np.random.default_rng(n1 * 10 + d)
    K = 3
    v = rng.standard_normal((n1,) * d + (K,))
    v[..., 0] *= 10.0 ** rng.uniform(-12, 12, size=v.shape[:-1])   # dynamic range
    v[..., 1] = 1e6 + rng.uniform(-1, 1, size=v.shape[:-1]) * 1e-4  # near-cancelling
    v[..., 2] = rng.choice([-1.0, 1.0], size=v.shape[:-1]) * 2.0 ** 40
    c, err = rf._dct_coefficients(v, d)
    ref = dctn(v, type=2, axes=tuple(range(d))) / n1 ** d
    for ax in range(d):
        sl = [slice(None)] * ref.ndim
        sl[ax] = 0
        ref[tuple(sl)] *= 0.5
    assert np.all(np.abs(c - ref) <= 1e-12 * np.abs(v).max(axis=tuple(range(d))))
    with mpmath.workdps(50):
        # the exact transform, axis by axis on object arrays of mpf
        Dm = np.array([[mpmath.cos(mpmath.pi * m * (2 * j + 1) / (2 * n1)) * 2 / n1
                        for j in range(n1)] for m in range(n1)], dtype=object)
        X = np.vectorize(lambda t: mpmath.mpf(float(t)), otypes=[object])(v)
        for ax in range(d):
            X = np.moveaxis(np.tensordot(Dm, X, axes=([1], [ax])), 0, ax)
            sl = [slice(None)] * X.ndim
            sl[ax] = 0
            X[tuple(sl)] = X[tuple(sl)] / 2
        for k in range(K):
            tot = mpmath.fsum(abs(mpmath.mpf(float(c[al + (k,)])) - X[al + (k,)])
                              for al in np.ndindex(*(n1,) * d))
            assert tot <= err[k], (k, float(tot), err[k])
            assert tot > 0 or n1 == 1


def test_the_cosine_table_is_rounded_to_nearest():
    # every entry the double nearest cos(pi r / (2 n1)) at 50 digits (exact
    # zeros and ones exact), for n1 up to 61
    for n1 in (1, 2, 3, 7, 11, 61):
        t = rf._cos_table(n1)
        with mpmath.workdps(50):
            for r in range(4 * n1):
                ex = mpmath.cos(mpmath.pi * r / (2 * n1))
                lo, hi = np.nextafter(t[r], -np.inf), np.nextafter(t[r], np.inf)
                assert abs(mpmath.mpf(float(t[r])) - ex) <= min(
                    abs(mpmath.mpf(float(lo)) - ex), abs(mpmath.mpf(float(hi)) - ex))
        assert np.array_equal(rf._cheb_nodes(n1), t[1:2 * n1:2])


# --------------------------------------------------------------------------
# the family's bound on adversarial families
# --------------------------------------------------------------------------
def _points(fam, n_rand, seed):
    """Exact scaled test points: the exact nodes (where the interpolant meets
    the perturbed values), the ends and random points (d = 1); a node
    subgrid, corners and random points (d > 1)."""
    rng = np.random.default_rng(seed)
    x = _exact_nodes(fam.n1)
    with mpmath.workdps(50):
        if fam.d == 1:
            step = 1 if fam.n1 <= 21 else 6
            pts = [[xj] for xj in x[::step] + x[-3:]] + [[mpmath.mpf(1)], [mpmath.mpf(-1)]]
        else:
            sel = [0, 1, fam.n1 // 2, fam.n1 - 1]
            pts = [[x[sel[j]] for j in idx] for idx in np.ndindex(*(len(sel),) * fam.d)]
            pts += [[mpmath.mpf(s) for s in c] for c in np.ndindex(*(2,) * fam.d)]
        pts += [[mpmath.mpf(float(v)) for v in row]
                for row in rng.uniform(-1, 1, size=(n_rand, fam.d))]
    return pts


@pytest.mark.parametrize("N,box", [
    (10, {"arm_mass": (1000.0, 1000.0 + 2.0 ** -10)}),      # narrow, far from 0
    (10, {"arm_mass": (0.5, 3.0)}),
    (1, {"arm_mass": (0.5, 3.0)}),
    (60, {"arm_mass": (250.0, 250.0 + 1e-6)}),
    (10, {"arm_mass": (1000.0, 1000.0 + 2.0 ** -10), "human_gain": (300.0, 300.0 + 1e-7)}),
    (4, {"arm_mass": (0.5, 3.0), "arm_damping": (2.0, 50.0), "human_gain": (100.0, 500.0)}),
])
def test_family_bound_contains_the_true_error(N, box):
    f = _cols(N, len(box))
    fam = _Synth(N, box, f)
    worst = _worst_error(fam, f, _points(fam, 12 if N < 20 else 2, N))
    assert np.all(worst <= fam.ea), (worst, fam.ea)
    assert np.all(fam.eb < 1e-290)   # b = 0: only the underflow allowances


def test_a_ten_times_smaller_bound_fails():
    # where the nodes' rounding dominates (a 1e-3 wide box at 1000: the
    # nodes' offsets 1e-10 scaled), the bound of T_10 is attained within a
    # factor 10 at the exact nodes: a tenth of it misses the true error
    box = {"arm_mass": (1000.0, 1000.0 + 2.0 ** -10)}
    f = _cols(10, 1)
    fam = _Synth(10, box, f)
    worst = _worst_error(fam, f, _points(fam, 0, 0))
    assert worst[0] <= fam.ea[0]
    assert worst[0] > 0.1 * fam.ea[0], (worst[0], fam.ea[0])
    # and the bound without the nodes' term (the code before audit14: the
    # values treated as taken at the exact nodes) misses it
    assert worst[0] > rf._lebesgue(11) * (2.0 ** -52 + 1e-12)


def test_sub_cells_bound_contains_the_true_error():
    # the change of variables onto cells (dyadic, the box's edges included):
    # the cell's tensors at exact points t against f(c + r t) at 50 digits,
    # within the cell's bound (the family's own included)
    N = 10
    box = {"arm_mass": (0.5, 3.0), "human_gain": (100.0, 500.0)}
    f = _cols(N, 2)
    fam = _Synth(N, box, f)
    lo = np.array([[-1.0, -1.0], [0.5, -0.25], [-2.0 ** -20, 1 - 2.0 ** -12]])
    hi = np.array([[1.0, 1.0], [1.0, 0.0], [2.0 ** -20, 1.0]])
    Ta, Tb, ea, eb = fam.sub(lo, hi)
    deg = rf._simplex(fam.n1, 2)["deg"]
    rng = np.random.default_rng(5)
    with mpmath.workdps(50):
        for ci in range(lo.shape[0]):
            for t in list(np.ndindex(2, 2)) + [tuple(r) for r in rng.uniform(-1, 1, (6, 2))]:
                t = [mpmath.mpf(float(2 * v - 1) if isinstance(v, (int, np.integer)) else
                                float(v)) for v in t]
                u = [mpmath.mpf(float(0.5 * (lo[ci, i] + hi[ci, i])))
                     + mpmath.mpf(float(0.5 * (hi[ci, i] - lo[ci, i]))) * t[i] for i in range(2)]
                ref = f(u)
                Ts = [[_cheb_T(n, ti) for n in range(fam.n1)] for ti in t]
                for k in range(Ta.shape[-1]):
                    mine = mpmath.fsum(mpmath.mpf(float(Ta[ci, q, k])) * Ts[0][al[0]] * Ts[1][al[1]]
                                       for q, al in enumerate(deg))
                    assert abs(mine - ref[k]) <= ea[ci, k]


@pytest.mark.parametrize("c,r", [(0.0, 1.0), (-0.375, 0.125), (0.75, 0.25), (0.0, 2.0 ** -20),
                                 (1 - 2.0 ** -30, 2.0 ** -30)])
def test_change_of_variables_rows_within_their_bound(c, r):
    # P~_n(t) = sum_m M~[n, m] T_m(t) against T_n(c + r t) at 50 digits on a
    # fine grid of t, for n <= N = 20: within eps of rf._sub_error
    n1 = 21
    M = np.tril(rf._sub_matrices(np.array([c]), np.array([r]), n1))
    psi, eps = rf._sub_error(M, np.array([c]), np.array([r]), n1 - 1)
    assert psi[0] == pytest.approx(1.0, abs=1e-12)
    worst = 0.0
    with mpmath.workdps(50):
        for t in np.linspace(-1, 1, 41):
            t = mpmath.mpf(float(t))
            Tt = [_cheb_T(m, t) for m in range(n1)]
            y = mpmath.mpf(c) + mpmath.mpf(r) * t
            for n in range(n1):
                p = mpmath.fsum(mpmath.mpf(float(M[0, n, m])) * Tt[m] for m in range(n + 1))
                worst = max(worst, float(abs(p - _cheb_T(n, y))))
    assert worst <= eps[0]
    assert eps[0] < 1e-11


def test_node_values_b_bound_covers_the_subtraction(monkeypatch):
    # b = c1 - a rounds by up to u |c1 - a|: a = 3, c1 = 1/4 + 2^-52 give
    # b = -11/4 + 2^-52, a tie, rounded by 2^-52, above the former allowance
    # 2 eps |c1| = 2^-53 (the code before audit14 fails the last assertion)
    a = np.array([[1.0, 3.0]])
    c1 = np.array([[1.0, 0.25 + 2.0 ** -52]])
    calls = iter([(a, np.zeros_like(a), None), (c1, np.zeros_like(c1), None)])
    monkeypatch.setattr(rf, "_coefficients", lambda *args, **kw: next(calls))
    f = object.__new__(rf._Family)
    f.task, f.user, f.design = "path", "human", {}
    _, b, _, eb = f._node_values({})
    with mpmath.workdps(50):
        exact = mpmath.mpf(float(c1[0, 1])) - mpmath.mpf(float(a[0, 1]))
        err = float(abs(mpmath.mpf(float(b[0, 1])) - exact))
    assert err == 2.0 ** -52 and 2 * rf._EPS * abs(c1[0, 1]) < err
    assert err <= eb[0, 1]
