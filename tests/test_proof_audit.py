"""Soundness checks of this session's new certificates and proofs (audit5).

:func:`analysis.polycluster._rouche_discs` (the Rouche disc against the
linear part, for near-double roots) at centres where its Taylor term
decides, and the per-cell proofs of box gain maps (:mod:`analysis.boxmap`)
next to the robust set's ends (where the set is not certified:
tests/test_boxmap.py's sampled box map, which builds that map).  Each
test fails with its term or condition weakened (mutation testing, named per
test), which no earlier test caught.

Reference values: the roots the polynomials are built from (closed forms
``(w + a)^3 q(w)`` with exact coefficients); the robust ``k_d`` set of
:func:`analysis.robust.robust_stable_kd`, called on its own (where the
proof must end), and the map's own sampled-operator verdict (stable cells
exist, so the check is not vacuous).
"""

import numpy as np

from analysis.polystab import _p_and_dp


def _rouche_at(cv, exps, z):
    """The Rouche radii about the centres ``z`` (k,) of one polynomial
    (``cv`` at descending ``exps``), from ``p`` evaluated there (the bounds
    of :func:`analysis.polycluster._direct_discs`, coefficients exact)."""
    from analysis.polycluster import _rouche_discs

    nd = int(exps[0])
    zc = z[:, None]
    cvm = np.repeat(cv[None, :], z.size, axis=0)
    p, dp = _p_and_dp(zc, cvm, exps)
    S, dS = _p_and_dp(np.abs(zc), np.abs(cvm), exps)
    g = 10.0 * (nd + 1) * np.finfo(float).eps
    num, den = (np.abs(p) + g * S)[:, 0], (np.abs(dp) - g * dS)[:, 0]
    return _rouche_discs(num, den, np.abs(z), np.abs(cvm), exps, 0.0)


def test_rouche_discs_refuse_a_triple_root_seen_from_outside():
    # p = (w + a)^3 q(w): from a centre at distance d of the triple root,
    # |p| / |p'| = d / 3, so the radius 2 |p| / |p'| = 2 d / 3 holds no root;
    # Rouche against the linear part must refuse it (its Taylor term
    # r^2 / 2 S_2 decides: (1 + 4/3 (1 + 2/3)) |p| > 2 |p|).  Centres near
    # the simple roots +-2i of the quintic are accepted (the test is not
    # vacuous) and hold one.  Fails with the remainder r^2 / 2 S_2 taken
    # 10 times smaller (every centre beside the triple root accepted, none
    # holding a root); the kernel's own test (near-double pairs) does not
    cases = [  # (coefficients, exponents, roots): exact in binary
        (np.array([1.0, 3.0, 3.0, 1.0]), np.array([3, 2, 1, 0]), [-1.0] * 3),
        (np.array([1.0, 1.5, 0.75, 0.125]), np.array([3, 2, 1, 0]), [-0.5] * 3),
        (np.array([1.0, 3.0, 7.0, 13.0, 12.0, 4.0]), np.arange(5, -1, -1),
         [-1.0] * 3 + [2j, -2j]),
    ]
    rng = np.random.default_rng(1)
    n_simple = 0
    for cv, exps, roots in cases:
        roots = np.asarray(roots, dtype=complex)
        np.testing.assert_array_equal(np.poly(roots).real, cv)  # the closed form
        d = 10.0 ** rng.uniform(-3, 0, 100)
        z = roots[0] + np.concatenate([d * np.exp(1j * rng.uniform(-0.3, 0.3, 100)), d])
        if roots.size > 3:  # next to the simple root 2i: accepted
            z = np.concatenate([z, 2j * (1.0 + 10.0 ** rng.uniform(-12, -4, 40)
                                         * np.exp(2j * np.pi * rng.random(40)))])
        r = _rouche_at(cv, exps, z)
        fin = np.isfinite(r)
        hold = (np.abs(z[:, None] - roots[None, :]) <= r[:, None]).any(axis=1)
        assert np.all(hold[fin])
        assert not fin[:200].any()  # beside the triple root: refused
        n_simple += int(fin[200:].sum())
    assert n_simple >= 30


# --- box maps (analysis.boxmap): stable proved only inside a certified robust set

#: The tick-rate path loop with a 2-tick operator delay (Edge Theorem: the
#: robust k_d set is certified) and an arm box, as tests/test_boxmap.py.
_TICK = dict(sensor_period=1 / 300, sensor_latency=1 / 300, human_delay=2 / 300)
_BOX = dict(arm_mass=(0.5, 1.0), arm_stiffness=(100.0, 1000.0))


def test_box_map_cells_within_the_tolerance_of_the_set_end_are_not_proved():
    # k_d values 3 .. 0.5 tolerances (5 values) below the upper end of the robust set
    # (analysis.robust.robust_stable_kd, called here on its own): the set is
    # proved only with its ends moved in by the tolerance, so the cells
    # within it are stable (every sampled operator) but not proved.  Fails
    # with the tolerance dropped from boxmap's proof (every cell proved)
    from analysis.gainmap import gain_map
    from analysis.robust import robust_stable_kd

    s = robust_stable_kd("path", "human", force=2.0, arm_damping=6.45, **_TICK, **_BOX)
    assert s.certified and s.tolerance > 0
    hi = [h for lo, h in s.intervals if h < 1.0][0]
    tol = s.tolerance
    m = gain_map("path", "human", x=("force", 2.0, 2.5, 2),
                 y=("k_d", hi - 3 * tol, hi - 0.5 * tol, 5), arm_damping=6.45, **_TICK, **_BOX)
    ys, st, pr = np.asarray(m.y), np.asarray(m.stable)[:, 0], np.asarray(m.proved)[:, 0]
    assert np.all(ys[pr & st] < hi - tol)
    inner = ys > hi - tol  # -0.5 tol (the others: -3, -2.4, -1.75, -1.1)
    assert st[inner].all() and not pr[inner].any()  # stable, within the tolerance
    assert pr[~inner].all()  # farther in: proved
