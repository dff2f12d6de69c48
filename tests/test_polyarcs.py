"""The delay ring's crossings count in closed form (analysis.polyarcs) and the
polish's step discs and lost starts (analysis.polycluster._polish), issue 12.

Reference values: the zero counts of ``z^e T(z) + b`` in ``|z| < R`` from
``numpy.linalg.eigvals`` of the companion matrix (an independent route; at
degrees 13-47 with coefficients of order 1 its roots are accurate to ~1e-12,
inside the gaps the circles are drawn with, >= 3e-11 relative), and the
sampled crossings count (analysis.polyring._ring_arcs, the route the closed
form goes before).  A count the closed form accepts must equal the
reference; refusals are allowed and counted (a kernel that refuses
everything fails).
"""

import numpy as np
import pytest

from analysis import polycluster, polyring
from analysis.polystab import _companion_roots, _p_and_dp

from test_polydelay import _delay_lines


def _closed_only(monkeypatch):
    """_ring_count with the sampled arcs refusing every row: what it then
    accepts is the closed form's."""
    monkeypatch.setattr(polyring, "_ring_arcs",
                        lambda P: (np.zeros(P["R"].size, dtype=np.int64),
                                   np.zeros(P["R"].size, dtype=bool)))


def _circles(rng, roots, nd, near):
    """Radii: half way between two consecutive moduli or anywhere between
    them, or (``near``) within 1e-10..1e-4 relative of a root's modulus;
    rows whose nearest modulus is closer than 3e-11 relative are dropped."""
    n = roots.shape[0]
    am = np.abs(roots)
    if near:
        rj = am[np.arange(n), rng.integers(0, nd, n)]
        R = rj * (1.0 + 10.0 ** rng.uniform(-10, -4, n) * rng.choice([-1.0, 1.0], n))
    else:
        mods = np.sort(am, axis=1)
        j = rng.integers(nd - 6, nd, n)
        lo, hi = mods[np.arange(n), j - 1], mods[np.arange(n), j]
        u = rng.random(n)
        R = np.where(u < 0.5, 0.5 * (lo + hi), lo + (hi - lo) * rng.uniform(0.001, 0.999, n))
    use = np.min(np.abs(am - R[:, None]), axis=1) / R > 3e-11
    return R, use


@pytest.mark.parametrize("e,dT,near", [(20, 2, False), (45, 2, False), (45, 1, False),
                                       (45, 2, True), (12, 2, True), (30, 1, True)])
def test_closed_form_counts_equal_the_companion_counts(monkeypatch, e, dT, near):
    _closed_only(monkeypatch)
    rng = np.random.default_rng(11 + e + 7 * dT + near)
    cv, exps, nd, roots = _delay_lines(rng, 300, e, dT)
    R, use = _circles(rng, roots, nd, near)
    cv, roots, R = cv[use], roots[use], R[use]
    ref = np.sum(np.abs(roots) < R[:, None], axis=1)
    c, ok = polyring._ring_count(cv, exps, nd, R, 0.0)
    np.testing.assert_array_equal(c[ok], ref[ok])
    assert ok.mean() > 0.5
    # the box of coefficients (crel > 0): fewer rows, never a wrong count
    c, ok = polyring._ring_count(cv, exps, nd, R, 1e-10)
    np.testing.assert_array_equal(c[ok], ref[ok])
    assert ok.mean() > 0.3


def test_closed_form_agrees_with_the_sampled_arcs():
    # rows both decide: the same count (each against the companion count too)
    from analysis import polyarcs

    rng = np.random.default_rng(5)
    cv, exps, nd, roots = _delay_lines(rng, 400, 45)
    R, use = _circles(rng, roots, nd, False)
    cv, roots, R = cv[use], roots[use], R[use]
    ref = np.sum(np.abs(roots) < R[:, None], axis=1)
    seen = {}
    orig = polyring.closed_arcs

    def spy(P):
        lost, ok = orig(P)
        seen["P"], seen["closed"] = P, (lost.copy(), ok.copy())
        return lost, ok

    polyring.closed_arcs = spy
    try:
        c, ok = polyring._ring_count(cv, exps, nd, R, 0.0)
    finally:
        polyring.closed_arcs = orig
    np.testing.assert_array_equal(c[ok], ref[ok])
    P = seen["P"]
    lost_c, ok_c = seen["closed"]
    lost_s, ok_s = polyring._ring_arcs(dict(P))
    both = ok_c & ok_s & (P["mchi"] > 0.5)
    assert both.sum() > 100
    np.testing.assert_array_equal(lost_c[both], lost_s[both])
    assert polyarcs._DELTA < 1e-6


def test_empty_bad_set_counts_every_crossing(monkeypatch):
    # T's roots (modulus 1.5) outside a ring of modulus ~(|b| / |T|)^(1/e)
    # ~ 0.8: on |z| = 1.1 every crossing counts, count e + 0
    _closed_only(monkeypatch)
    e = 40
    T = np.real(np.poly([1.5 * np.exp(0.7j), 1.5 * np.exp(-0.7j)]))
    cv = np.array([[T[0], T[1], T[2], b] for b in (1e-4, -1e-4, 3e-5)])
    exps = np.array([e + 2, e + 1, e, 0])
    roots = _companion_roots(cv, e + 2 - exps, e + 2)
    R = np.full(3, 1.1)
    ref = np.sum(np.abs(roots) < R[:, None], axis=1)
    assert np.all(ref == e)
    c, ok = polyring._ring_count(cv, exps, e + 2, R, 0.0)
    assert ok.all()
    np.testing.assert_array_equal(c, ref)


def test_closed_form_refuses_a_root_on_the_circle(monkeypatch):
    # b chosen so that z = R is a root (to rounding): no count is claimed
    _closed_only(monkeypatch)
    e, R = 30, 0.9
    T = np.array([1.0, -0.3, 0.02])
    b = -(R ** e) * np.polyval(T, R)
    cv = np.array([[1.0, -0.3, 0.02, b]])
    exps = np.array([e + 2, e + 1, e, 0])
    _, ok = polyring._ring_count(cv, exps, e + 2, np.array([R]), 0.0)
    assert not ok[0]
    # the same circle a little larger: decided, the companion count
    roots = _companion_roots(cv, e + 2 - exps, e + 2)[0]
    R2 = np.array([R * (1.0 + 1e-6)])
    c, ok = polyring._ring_count(cv, exps, e + 2, R2, 0.0)
    assert ok[0] and c[0] == np.sum(np.abs(roots) < R2[0])


def _former_polish(cv, exps, nd, crel, z):
    """analysis.polycluster._polish before the lost starts (written out)."""
    from analysis.polystab import _U

    with np.errstate(all="ignore"):
        live = np.arange(z.shape[0])
        for _ in range(polycluster._STEPS):
            zl = z[live]
            p, dp = _p_and_dp(zl, cv[live], exps)
            step = p / dp
            z[live] = zl - step
            moving = ~(np.abs(step) <= 1e-15 * np.abs(zl)).all(axis=1)
            live = live[moving]
            if not live.size:
                break
        p, dp = _p_and_dp(z, cv, exps)
        az = np.abs(z)
        S, dS = _p_and_dp(az, np.abs(cv), exps)
        gamma = 10.0 * (nd + 1) * np.finfo(float).eps + crel
        den = np.abs(dp) - gamma * dS
        e = nd * (np.abs(p) + gamma * S) / np.where(den > 0, den, np.nan) * (1.0 + 16.0 * _U)
    e[~np.isfinite(e) | ~np.isfinite(z)] = np.inf
    z = np.where(z.imag < 0, z.conj(), z)
    return z, e


def _exact_disc(c, exps, nd, z):
    """``nd |p(z)| / |p'(z)|`` in 40-digit arithmetic (mpmath) for the
    double coefficients ``c`` at ``exps``: the Newton inclusion radius
    about ``z`` without rounding (a disc of this radius holds a root)."""
    import mpmath

    with mpmath.workdps(40):
        w = mpmath.mpc(z.real, z.imag)
        p = sum(mpmath.mpf(float(cj)) * w ** int(ej) for cj, ej in zip(c, exps))
        dp = sum(mpmath.mpf(float(cj)) * int(ej) * w ** (int(ej) - 1)
                 for cj, ej in zip(c, exps) if ej > 0)
        return float(nd * abs(p) / abs(dp))


@pytest.mark.parametrize("C", [1, 3])
def test_polish_accepted_discs_hold_a_root(C):
    # starts near the ring, far outside every root (|z| up to 1e5),
    # non-finite and anywhere in |z| < 2: every disc _polish reports as
    # accepted (2 e <= 1e-9 max(1, |z|)) is at least the exact-arithmetic
    # Newton radius about its iterate (mpmath, 40 digits: an independent
    # evaluation) and holds a companion root (accurate to ~1e-12 here);
    # the step discs (analysis.polystab._step_disc) and the lost starts
    # (far and non-finite) lose no start the former polish (written out
    # above: Newton to 1e-15 steps, the disc from p at the end) accepts
    rng = np.random.default_rng(2)
    cv, exps, nd, roots = _delay_lines(rng, 300, 45)
    big = roots[np.arange(300), np.argmax(np.abs(roots), axis=1)]
    kinds = rng.integers(0, 4, (300, C))
    z0 = np.where(kinds == 0, big[:, None] * (1 + 1e-3 * rng.standard_normal((300, C))),
                  np.where(kinds == 1, 10.0 ** rng.uniform(0.5, 5, (300, C))
                           * np.exp(1j * rng.uniform(0, 6.3, (300, C))),
                           np.where(kinds == 2, np.nan + 0j,
                                    rng.uniform(-2, 2, (300, C)) + 1j * rng.uniform(-2, 2, (300, C)))))
    z_new, e_new = polycluster._polish(cv, exps, nd, 0.0, z0.copy())
    z_old, e_old = _former_polish(cv, exps, nd, 0.0, z0.copy())
    acc_old = 2.0 * e_old <= 1e-9 * np.maximum(1.0, np.abs(z_old))
    acc_new = 2.0 * e_new <= 1e-9 * np.maximum(1.0, np.abs(z_new))
    far = polycluster._far_bound(cv, exps, nd)
    assert acc_old.sum() > 60 and (np.abs(z0) > 4.0 * far).sum() > 30
    assert not np.any(acc_old & ~acc_new)
    ri, ci = np.nonzero(acc_new)
    for i, j in zip(ri, ci):
        zz = z_new[i, j]
        assert e_new[i, j] >= _exact_disc(cv[i], exps, nd, zz)
        rr = np.concatenate([roots[i], roots[i].conj()])
        assert np.min(np.abs(rr - zz)) <= e_new[i, j] + 1e-11 * abs(zz)
    # the same root as the former polish, to its discs
    both = acc_old & acc_new
    assert np.all(np.abs(z_new[both] - z_old[both]) <= e_new[both] + e_old[both])


@pytest.mark.parametrize("steps,lo,hi", [(1, -7, -3), (2, -9, -5)])
def test_step_disc_bounds_the_exact_disc(steps, lo, hi):
    # analysis.polystab._step_disc (the disc about z' = z - p/p' from the
    # evaluation at z) against the exact-arithmetic Newton radius about z'
    # (mpmath, 40 digits), from starts 10^lo..10^hi relative off a root:
    # after one step z' is not converged (the exact radius is set by the
    # step's square, the Taylor term of the bound), after two it is (the
    # rounding term); never below the exact radius, and accepted (2 e <=
    # 1e-9 max(1, |z|)) wherever the exact radius is below 1e-11
    from analysis.polystab import _step_disc

    rng = np.random.default_rng(4 + steps)
    cv, exps, nd, roots = _delay_lines(rng, 60, 45)
    r0 = roots[np.arange(60), rng.integers(0, nd, 60)]
    z = (r0 * (1.0 + 10.0 ** rng.uniform(lo, hi, 60)
               * np.exp(1j * rng.uniform(0, 6.3, 60))))[:, None]
    for _ in range(steps):
        p, dp = _p_and_dp(z, cv, exps)
        step = p / dp
        zp, z = z, z - step
    a_z, a_s = np.abs(zp), np.abs(step)
    S, dS = _p_and_dp(a_z, np.abs(cv), exps)
    e = _step_disc(np.abs(dp), a_z, a_s, S, dS, nd, 0.0)[:, 0]
    fin = np.isfinite(e)
    assert fin.mean() > 0.9
    exact = np.array([_exact_disc(cv[i], exps, nd, z[i, 0]) for i in range(60)])
    assert np.all(e[fin] >= exact[fin])
    small = 2.0 * exact <= 1e-11 * np.maximum(1.0, np.abs(z[:, 0]))
    acc = 2.0 * e <= 1e-9 * np.maximum(1.0, np.abs(z[:, 0]))
    assert np.all(acc[small])
    if steps == 1:  # the Taylor term decides: the exact radii above 1e-14
        assert np.sum(exact[fin] > 1e-14) > 40
    else:
        assert small.sum() > 40


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_row_reductions_equal_numpys(k):
    # analysis.polystab._rsum/_rprod/_rall (column by column) against
    # numpy's reductions along axis 1, bitwise, on values of mixed sign and
    # scale, C order and a strided view
    from analysis.polystab import _rall, _rprod, _rsum

    rng = np.random.default_rng(k)
    x = rng.standard_normal((5000, k)) * 10.0 ** rng.uniform(-8, 8, (5000, k))
    for a in (x, x[::3], np.asfortranarray(x)):
        np.testing.assert_array_equal(_rsum(a), a.sum(axis=1))
        np.testing.assert_array_equal(_rprod(a), np.prod(a, axis=1))
        np.testing.assert_array_equal(_rall(a > -1.0), np.all(a > -1.0, axis=1))


def test_first_pass_hopeless_rows_change_nothing(monkeypatch):
    # analysis.polydelay._hopeless: the rows it skips are refused by the full
    # first pass too, and every output of the others is bitwise the same
    from analysis import polydelay

    rng = np.random.default_rng(8)
    cv, exps, nd, roots = _delay_lines(rng, 400, 45)
    fast = polydelay._delay_line_radius(cv, exps, nd, 0.0)
    split = polydelay.top_split(exps, nd)
    tc, _, tail, texps = polydelay._parts(cv, exps, nd, 0.0, split)
    ar0 = np.abs(polydelay._top_roots(tc, split[2])).max(axis=1)
    skipped = polydelay._hopeless(ar0, tail, texps, split[1], nd)
    monkeypatch.setattr(polydelay, "_hopeless", lambda a, *r: np.zeros(a.shape, dtype=bool))
    full = polydelay._delay_line_radius(cv, exps, nd, 0.0)
    assert skipped.sum() > 50 and fast[2].sum() > 50
    assert not full[2][skipped].any()
    for a, b in zip(fast, full):
        np.testing.assert_array_equal(a, b)
