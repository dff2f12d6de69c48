"""Lifted multi-rate model vs a tick-level simulation; characteristic
polynomial vs poles; sympy-assembled vs numpy-assembled matrices.

The tick-level simulation below is written from the brief's definition of
the canonical loop (history arrays, sample-and-hold with latency, servo
and human delays) with the loop gains typed from the hand derivation
``a = c (1 - c_tau) F s k_d / (1 - k_d)``, ``h = c c_tau K_h`` and, for
the cone, the hand-derived rotation factors of the rotating error frame
(:func:`_kappa`: the fixture's command formed at tick ``i`` of a frame
acts ``d + L N + i`` ticks after its sample, the human's ``d`` ticks after
its axis was taken); it shares no code with :mod:`symbolic.plants` except
the state ordering used to read its initial history from a random lifted
state.
"""

import re

import numpy as np
import pytest
import sympy as sp

from symbolic import characteristic_coefficients, closed_loop, plant_arrays
from symbolic import structure_of
from symbolic.derive import SYMBOLS as S
from symbolic.derive import characteristic_polynomial, tick_model
from symbolic.timing import Structure

TASK_USERS = [(t, u) for t in ("path", "rcm") for u in ("perfect", "human")]


def _design(rng, task, user, *, d, N, L, dh):
    T = 1 / 300
    kw = dict(c=0.004 if task == "path" else 5.0,
              c_tau=float(rng.uniform(0.1, 0.9)),
              k_d=float(rng.uniform(0.005, 0.05)),
              force=2.0 if task == "path" else 0.2,
              servo_period=T, servo_delay=d * T, sensor_period=N * T,
              sensor_latency=L * N * T,
              error_scale=1000.0 if task == "path" else 1.0)
    if user == "human":
        kw.update(human_gain=float(rng.uniform(50, 300) if task == "path"
                                   else rng.uniform(0.05, 0.3)),
                  human_delay=dh * T)
    return kw


def _hand_gains(kw):
    a = (kw["c"] * (1 - kw["c_tau"]) * kw["force"] * kw["error_scale"]
         * kw["k_d"] / (1 - kw["k_d"]))
    h = kw["c"] * kw["c_tau"] * kw.get("human_gain", 0.0)
    return a, h


def _kappa(age, kw, task):
    """Hand derivation: a correction about e_phi(phi - age alpha) integrated
    over the application tick while the tool turns by alpha = c F T:
    int_0^1 cos((age + 1 - s) alpha) ds; 1 for the straight path."""
    if task == "path":
        return 1.0
    alpha = kw["c"] * kw["force"] * kw["servo_period"]
    return (np.sin((age + 1) * alpha) - np.sin(age * alpha)) / alpha


def _lag(name, N):
    """Ticks back in time of a state, and whether it is a velocity."""
    if name == "e":
        return 0, False
    mt = re.fullmatch(r"([ev])\[k-(\d+)\]", name)
    if mt:
        return int(mt.group(2)), mt.group(1) == "v"
    mf = re.fullmatch(r"e\[\(j-(\d+)\)N\]", name)
    assert mf, name
    return int(mf.group(1)) * N, False


def _tick_simulation(kw, X0, r, st, task):
    """Simulate the linear tick loop frame by frame from lifted state X0.

    Returns the lifted states reconstructed from the histories at each frame
    start and the held measured errors, shape (J+1, n) and (J,).
    """
    d, N, L, dh = (st.servo_delay_ticks, st.sensor_ticks,
                   st.latency_frames, st.human_delay_ticks)
    T, s = kw["servo_period"], kw["error_scale"]
    a, h = _hand_gains(kw)
    J = len(r)
    K = J * N
    P = 1 + max(d, dh, L * N, st.error_line) + N  # history padding
    e = np.zeros(P + K + 1)
    v = np.zeros(P + K + 1)
    names = st.state_names()
    # initial history from the lifted state
    for i, nm in enumerate(names):
        lag, is_v = _lag(nm, N)
        (v if is_v else e)[P - lag] = X0[i]
    y = np.zeros(J)
    km = [_kappa(d + L * N + i, kw, task) for i in range(N)]
    kh = _kappa(d, kw, task)
    for j in range(J):
        em = s * e[P + (j - L) * N]  # held sample, L frames old
        y[j] = em
        x = em - r[j]
        for i in range(N):
            k = P + j * N + i
            # brief's linear law with the rotating error frame
            v[k] = -(a / s) * km[i] * x - h * kh * e[k - dh]
            e[k + 1] = e[k] + T * v[k - d]
    Xs = np.zeros((J + 1, len(names)))
    for j in range(J + 1):
        k = P + j * N
        for i, nm in enumerate(names):
            lag, is_v = _lag(nm, N)
            Xs[j, i] = (v if is_v else e)[k - lag]
    return Xs, y


STRUCTURES = [  # (d, N, L, d_h)
    (0, 1, 0, 0), (1, 1, 0, 0), (2, 1, 1, 3), (1, 10, 1, 0), (0, 4, 0, 0),
    (3, 4, 2, 0), (5, 2, 1, 1), (1, 10, 1, 45), (12, 5, 1, 7), (4, 4, 0, 9),
]


@pytest.mark.parametrize("task,user", TASK_USERS)
@pytest.mark.parametrize("d,N,L,dh", STRUCTURES)
def test_lifted_model_matches_tick_simulation(task, user, d, N, L, dh):
    if user == "perfect":
        dh = 0
    rng = np.random.default_rng(d + 10 * N + 100 * L + 1000 * dh)
    kw = _design(rng, task, user, d=d, N=N, L=L, dh=dh)
    pa = plant_arrays(task, user, **kw)
    st = structure_of(servo_period=kw["servo_period"],
                      servo_delay=kw["servo_delay"],
                      sensor_period=kw["sensor_period"],
                      sensor_latency=kw["sensor_latency"],
                      human_delay=kw.get("human_delay", 0.0))
    assert pa.structure == st.as_dict()
    J = 300
    X0 = rng.standard_normal(pa.n_states)
    r = rng.standard_normal(J)
    Xs, ys = _tick_simulation(kw, X0, r, st, task)
    X = X0.copy()
    A, B, C = pa.A, pa.B[:, 0], pa.C[0]
    for j in range(J):
        scale = max(np.abs(Xs[j]).max(), 1.0)
        assert abs(C @ X - ys[j]) <= 1e-10 * max(abs(ys[j]), scale)
        np.testing.assert_allclose(X, Xs[j], rtol=0, atol=1e-10 * scale)
        X = A @ X + B * r[j]


@pytest.mark.parametrize("task,user", TASK_USERS)
def test_lifted_dt_and_shapes(task, user):
    rng = np.random.default_rng(0)
    kw = _design(rng, task, user, d=1, N=10, L=1, dh=45)
    sys = closed_loop(task, user, **kw)
    assert sys.dt == kw["sensor_period"]
    kw2 = _design(rng, task, user, d=1, N=1, L=1, dh=4)
    assert closed_loop(task, user, **kw2).dt == kw2["servo_period"]


# --------------------------------------------------------------------------
# characteristic polynomial
# --------------------------------------------------------------------------
def _split_zero_roots(coef, tol=1e-12):
    """Number of trailing (near-)zero coefficients and the remaining core."""
    c = np.asarray(coef, dtype=float)
    k = 0
    while k < len(c) - 1 and abs(c[-1 - k]) <= tol * np.abs(c).max():
        k += 1
    return k, c[:len(c) - k]


@pytest.mark.parametrize("task,user", TASK_USERS)
@pytest.mark.parametrize("d,N,L,dh", STRUCTURES)
def test_poles_are_roots_of_characteristic_polynomial(task, user, d, N, L, dh):
    """Poles of closed_loop (python-control, eigenvalues) vs roots of the
    closed-form characteristic polynomial.  Its exact zero coefficients
    (deadbeat delay states) are counted against the smallest poles (the
    eigenvalue solver scatters a nilpotent Jordan block to ~eps^(1/size)),
    the other roots matched one to one (the human user with N > 1 through the
    lifted closed form, symbolic.plants._lifted_coefficients).  The
    det-interpolated and eigenvalue coefficients are compared as well (two
    independent numerical methods; sympy check below)."""
    if user == "perfect":
        dh = 0
    rng = np.random.default_rng(7 + d + N + L + dh)
    kw = _design(rng, task, user, d=d, N=N, L=L, dh=dh)
    kw["k_d"] = float(rng.uniform(0.05, 0.6))  # stable and unstable cases
    sys = closed_loop(task, user, **kw)
    coef = characteristic_coefficients(task, user, **kw)
    assert coef.shape == (sys.nstates + 1,)
    det = characteristic_coefficients(task, user, method="det", **kw)
    eig = characteristic_coefficients(task, user, method="eig", **kw)
    np.testing.assert_allclose(det, eig, rtol=0, atol=1e-12)
    np.testing.assert_allclose(coef, det, rtol=0, atol=1e-12)
    poles = sys.poles()
    k = 0
    while coef[len(coef) - 1 - k] == 0:
        k += 1
    order = np.argsort(np.abs(poles))
    if k:
        assert np.abs(poles[order[:k]]).max() < 1e-4
    if user == "human" and N > 1 and sys.nstates > 20:
        # the long delay line's small roots sit in coefficients ~1e-16 and
        # below (a cluster that neither eigenvalues nor numpy.roots resolve):
        # the poles away from 0 are roots of the closed form to a relative
        # residual of rounding size, and the dominant ones agree
        big = poles[np.abs(poles) > 0.05]
        res = np.abs(np.polyval(coef, big)) / np.polyval(np.abs(coef), np.abs(big))
        assert res.max() < 1e-10
        assert abs(np.abs(np.roots(coef)).max() - np.abs(poles).max()) < 1e-9
        return
    roots = np.roots(coef[:len(coef) - k])
    assert _match(poles[order[k:]], roots) < 1e-8


def _match(p, q):
    from scipy.optimize import linear_sum_assignment

    cost = np.abs(np.asarray(p)[:, None] - np.asarray(q)[None, :])
    assert cost.shape[0] == cost.shape[1]
    i, j = linear_sum_assignment(cost)
    return cost[i, j].max()


@pytest.mark.parametrize("task", ["path", "rcm"])
@pytest.mark.parametrize("d,N,L,dh", [(1, 2, 1, 1), (0, 3, 1, 2), (2, 2, 2, 3),
                                      (1, 3, 0, 4)])
def test_lifted_human_coefficients_equal_sympy(task, d, N, L, dh):
    """No closed form: the det-interpolated coefficients vs sympy's
    charpoly of the sympy-assembled lifted matrix (exact rationals)."""
    T = sp.Rational(1, 100)
    vals = {S["c"]: sp.Rational(7, 10), S["c_tau"]: sp.Rational(2, 5),
            S["k_d"]: sp.Rational(1, 4), S["F"]: sp.Rational(3, 2), S["T"]: T,
            S["s"]: 2, S["K_h"]: 3}
    st = Structure(d, N, L, dh)
    p = characteristic_polynomial(task, "human", st, display=False)
    ref = np.array([float(cf.subs(vals)) for cf in p.all_coeffs()])
    kw = dict(c=0.7, c_tau=0.4, k_d=0.25, force=1.5, servo_period=0.01,
              servo_delay=d * 0.01, sensor_period=N * 0.01,
              sensor_latency=L * N * 0.01, error_scale=2.0, human_gain=3.0,
              human_delay=dh * 0.01)
    for method in ("auto", "det", "eig"):
        coef = characteristic_coefficients(task, "human", method=method, **kw)
        np.testing.assert_allclose(coef, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("task", ["path", "rcm"])
def test_lifted_rows_in_one_block_are_the_row_loop_bitwise(task, monkeypatch):
    """symbolic.plant_lifted evaluates the lifted table's rows in one block
    (_row_sums) where rows times human-term cells are few; the row loop
    (each row's term added in turn: the route of a map whose human terms
    vary per cell) must give the same bits: dense and narrow coefficients
    and their bounds, N = 2..10, with and without the arm, the human terms
    one value and three."""
    from symbolic import plant_lifted
    from symbolic.plants import _structure_coefficients

    T = 1 / 300
    cases = []
    for N, d, L, dh, arm in ((2, 1, 1, 3, False), (5, 0, 1, 7, True), (10, 1, 1, 20, False),
                             (3, 2, 0, 1, True)):
        kw = dict(c=0.004 if task == "path" else 5.0, c_tau=0.3, force=2.0,
                  k_d=np.linspace(0.0, 0.6, 4), servo_period=T, servo_delay=d * T,
                  sensor_period=N * T, sensor_latency=L * N * T, error_scale=3.0,
                  human_delay=dh * T)
        if arm:
            kw.update(arm_mass=1.2, arm_damping=8.0, arm_stiffness=40.0)
        for hg in (25.0, np.array([0.0, 13.0, 250.0])[:, None]):
            for opt in ({}, dict(bound=True), dict(narrow=True),
                        dict(narrow=True, bound="max")):
                cases.append((dict(kw, human_gain=hg), opt))

    def bits(x):
        if isinstance(x, tuple):
            return tuple(bits(e) for e in x)
        if isinstance(x, int):
            return x
        a = np.asarray(x)
        return a.dtype.str, a.shape, a.tobytes()

    def run():
        return [bits(_structure_coefficients(task, "human", **kw, **opt))
                for kw, opt in cases]

    calls = []
    real = plant_lifted._row_sums
    monkeypatch.setattr(plant_lifted, "_row_sums",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    block = run()
    assert len(calls) >= 2 * len(cases)  # every case went through the block
    monkeypatch.setattr(plant_lifted, "_ROW_BLOCK", 0)  # the row loop
    assert run() == block


def test_characteristic_coefficients_vectorised():
    kd = np.linspace(0.01, 0.9, 7)[:, None]
    ct = np.linspace(0.0, 1.0, 5)[None, :]
    kw = dict(c=0.004, force=2.0, servo_period=1 / 300, servo_delay=1 / 300,
              sensor_period=1 / 30, sensor_latency=1 / 30, error_scale=22360.68)
    coef = characteristic_coefficients("path", "perfect", k_d=kd, c_tau=ct, **kw)
    A = plant_arrays("path", "perfect", k_d=kd, c_tau=ct, **kw).A
    assert coef.shape == (7, 5, 4)
    for i in range(7):
        for j in range(5):
            np.testing.assert_allclose(coef[i, j], np.poly(A[i, j]), atol=1e-12)


def _general_form_N1(d, m, L, dh, km=1, kh=1):
    """Hand form: z^{d+m}(z-1) + T a km z^{m-L} + T h kh z^{m-d_h}."""
    z, T, a, h = S["z"], S["T"], S["a"], S["h"]
    return sp.expand(z ** (d + m) * (z - 1) + T * a * km * z ** (m - L)
                     + T * h * kh * z ** (m - dh))


@pytest.mark.parametrize("d,L,dh", [(0, 0, 0), (1, 0, 2), (2, 1, 1),
                                    (0, 2, 3), (3, 2, 0)])
def test_sympy_charpoly_general_form_tick_rate(d, L, dh):
    """Sympy det(zI - A) equals the general N = 1 form (derived by hand:
    z e = e + T z^{-d} v, v = -a kappa(d + L) z^{-L} e - h kappa(d) z^{-d_h}
    e; kappa = 1 for the path, the rotation factor of the cone's rotating
    error frame, displayed as the function kappa(age))."""
    kappa = sp.Function("kappa")
    m = max(L, dh)
    for task in ("path", "rcm"):
        km, kh = (1, 1) if task == "path" else (kappa(d + L), kappa(d))
        p = characteristic_polynomial(task, "human", Structure(d, 1, L, dh))
        assert sp.expand(p.as_expr() - _general_form_N1(d, m, L, dh, km, kh)) == 0
        pr = characteristic_polynomial(task, "perfect", Structure(d, 1, L, 0))
        assert sp.expand(pr.as_expr() - _general_form_N1(d, L, L, 0, km)
                         .subs(S["h"], 0)) == 0


@pytest.mark.parametrize("d,N,L", [(1, 3, 1), (0, 2, 0), (2, 2, 1),
                                   (4, 3, 0), (3, 3, 2)])
def test_sympy_charpoly_lifted_perfect_form(d, N, L):
    """Lifted perfect user: z^{q+L+1}(z-1) + T a(K1 z + K2), d = qN + rho
    (hand derivation: the command formed at tick i of frame j is applied
    at tick jN + i + d, in frame j + q if i < N - rho, else j + q + 1, so
    e_{j+1} = e_j + T(-a/s)(K2 x_{j-q-1} + K1 x_{j-q}), x_j = s e_{j-L},
    K1 = sum_{i < N - rho} kappa(d + LN + i), K2 = the rest; path:
    K1 = N - rho, K2 = rho); divided by z if rho = 0; times z^k."""
    z, T, a = S["z"], S["T"], S["a"]
    kappa = sp.Function("kappa")
    q, rho = divmod(d, N)
    for task in ("path", "rcm"):
        if task == "path":
            K1, K2 = N - rho, rho
        else:
            K1 = sum(kappa(d + L * N + i) for i in range(N - rho))
            K2 = sum(kappa(d + L * N + i) for i in range(N - rho, N))
        core = z ** (q + L + 1) * (z - 1) + T * a * (K1 * z + K2)
        if rho == 0:
            core = sp.cancel(core / z)
        p = characteristic_polynomial(task, "perfect", Structure(d, N, L, 0))
        n = 1 + d + L
        deg = sp.degree(core, z)
        assert sp.expand(p.as_expr() - z ** (n - deg) * core) == 0


# --------------------------------------------------------------------------
# sympy-assembled matrices == numpy-assembled matrices
# --------------------------------------------------------------------------
SMALL = [(0, 1, 0, 0), (2, 1, 1, 3), (1, 3, 1, 0), (2, 2, 1, 1),
         (0, 2, 2, 1), (3, 2, 1, 4)]


@pytest.mark.slow
@pytest.mark.parametrize("task,user", TASK_USERS)
@pytest.mark.parametrize("d,N,L,dh", SMALL)
@pytest.mark.parametrize("kind", ["closed", "loop"])
def test_numpy_assembly_equals_sympy(task, user, d, N, L, dh, kind):
    if user == "perfect":
        dh = 0
    st = Structure(d, N, L, dh)
    m = tick_model(task, user, st, kind=kind)
    vals = {S["c"]: 0.7, S["c_tau"]: 0.35, S["k_d"]: 0.2, S["F"]: 1.3,
            S["T"]: 0.01, S["s"]: 3.0, S["K_h"]: 2.5}
    T = 0.01
    kw = dict(c=0.7, c_tau=0.35, k_d=0.2, force=1.3, servo_period=T,
              servo_delay=d * T, sensor_period=N * T, sensor_latency=L * N * T,
              error_scale=3.0)
    if user == "human":
        kw.update(human_gain=2.5, human_delay=dh * T)
    pa = plant_arrays(task, user, kind=kind, **kw)
    assert pa.state_names == m["states"]
    for name in ("A", "B", "C", "D"):
        ref = np.array(m[name].subs(vals), dtype=float)
        np.testing.assert_allclose(getattr(pa, name), ref, rtol=1e-13,
                                   atol=1e-15, err_msg=name)
