"""Inclusion discs of the map kernels at centres that are not roots (audit4).

The kernels' discs (:func:`analysis.polydelay._top_discs`,
:func:`analysis.polyring._box_top_discs`, :func:`analysis.polystab._step_disc`)
are called in the routes at nearly converged centres, where the rounding
allowance (``10 (n + 1) eps`` against a few ulp of actual rounding) is larger
than the terms that make them inclusion discs (the factor ``n`` of ``n |p| /
|p'|``, the box's spread, the Taylor term of a step): the tests of the routes
then pass with those terms removed.  Here the centres are far from converged,
so each term decides, and every disc is checked to hold a root.

Reference values: the roots the polynomials are built from (closed form:
``T = (z - r_1)(z - r_2)``, ``z^n - a`` with roots ``a^{1/n} e^{2 pi i k /
n}``), or companion eigenvalues of random polynomials (accurate to ~1e-13
here, far inside the disc radii of 1e-7..1e-1 of the roots' moduli tested).
Each test fails when its term is dropped from the kernel (checked by
mutation: ``dT *`` -> ``0.5 *`` in ``_top_discs``; ``+ D`` dropped in
``_box_top_discs``; ``- dl * M2`` dropped from ``_step_disc``'s denominator).
"""

import numpy as np
import pytest

from analysis.polystab import _p_and_dp


def _holds(centres, radii, roots, slack=1e-12):
    """Each disc ``|w - centres[i, j]| <= radii[i, j]`` holds one of
    ``roots[i]`` (rows of (m, k) and (m, n) arrays): bool (m, k)."""
    dist = np.abs(centres[:, :, None] - roots[:, None, :]).min(axis=2)
    return dist <= radii * (1.0 + slack) + slack * np.abs(centres)


def _clustered_quadratics(rng, m):
    """``m`` monic real quadratics with real, complex and clustered roots
    (separation 1e-6..1 of the modulus): coefficients (m, 3), roots (m, 2)."""
    roots = np.empty((m, 2), dtype=complex)
    for i in range(m):
        a = rng.uniform(0.2, 2.0) * rng.choice([-1.0, 1.0])
        sep = 10.0 ** rng.uniform(-6, 0)
        kind = i % 3
        if kind == 0:  # two real roots
            roots[i] = a, a * (1.0 + sep)
        elif kind == 1:  # a complex pair, imaginary part sep |a|
            roots[i] = a + 1j * sep * abs(a), a - 1j * sep * abs(a)
        else:  # +-a (the disc factor 2 is needed far outside them)
            roots[i] = abs(a), -abs(a)
    tc = np.ones((m, 3))
    tc[:, 1] = -(roots[:, 0] + roots[:, 1]).real
    tc[:, 2] = (roots[:, 0] * roots[:, 1]).real
    return tc, roots


@pytest.mark.parametrize("dT", [1, 2, 3])
def test_top_discs_hold_a_root_at_perturbed_centres(dT):
    # analysis.polydelay._top_discs (closed form for dT <= 2, Horner above)
    # at centres 1e-7..1 of the modulus off the roots (the discs' own
    # ok = pairwise disjoint is not required here: each disc alone must
    # hold a root, whatever its centre)
    from analysis.polydelay import _top_discs

    rng = np.random.default_rng(10 + dT)
    m = 600
    if dT == 2:
        tc, roots = _clustered_quadratics(rng, m)
    else:
        roots = rng.uniform(0.2, 2.0, (m, dT)) * rng.choice([-1.0, 1.0], (m, dT))
        tc = np.array([np.real(np.poly(r)) for r in roots])
        roots = roots.astype(complex)
    scale = np.abs(roots).max(axis=1, keepdims=True)
    off = 10.0 ** rng.uniform(-7, 0, (m, dT)) * scale * np.exp(1j * rng.uniform(0, 6.3, (m, dT)))
    centres = roots + off
    d, _ = _top_discs(tc, dT, centres.copy())
    fin = np.isfinite(d)
    assert fin.mean() > 0.95
    assert np.all(_holds(centres, np.where(fin, d, np.inf), roots)[fin])
    # the factor dT is needed: far outside +-a the exact |p/p'| is below
    # the distance to the roots (d / dT would miss them)
    if dT == 2:
        tight = ~_holds(centres, np.where(fin, d / dT, np.inf), roots)
        assert tight[fin].sum() > 20


def _pair_centres(rng, roots):
    """Centres off the roots of real quadratics as the routes pass them
    (:func:`analysis.polydelay._pair_rows`: a real pair on a real row, a
    conjugate pair on a complex one), 1e-7..1 of the modulus off."""
    m = roots.shape[0]
    scale = np.abs(roots).max(axis=1)
    real = roots[:, 0].imag == 0
    c = np.empty((m, 2), dtype=complex)
    off = 10.0 ** rng.uniform(-7, 0, (m, 2)) * scale[:, None]
    c[real] = roots[real].real + off[real] * rng.choice([-1.0, 1.0], (int(real.sum()), 2))
    z = roots[~real, 0] + off[~real, 0] * np.exp(1j * rng.uniform(0.1, 3.0, int((~real).sum())))
    c[~real, 0], c[~real, 1] = z, np.conj(z)
    return c


def test_top_discs_on_pair_rows_hold_a_root():
    # the same on the rows of real or conjugate pairs (ecbeba4: the second
    # column in real arithmetic, or the first's disc on a conjugate pair);
    # roots real (kind 0, 2) or a complex pair (kind 1) of
    # _clustered_quadratics, so that every row is a pair row
    from analysis.polydelay import _pair_rows, _top_discs

    rng = np.random.default_rng(51)
    tc, roots = _clustered_quadratics(rng, 900)
    centres = _pair_centres(rng, roots)
    assert _pair_rows(centres)
    d, _ = _top_discs(tc, 2, centres.copy())
    fin = np.isfinite(d)
    assert fin.mean() > 0.9
    assert np.all(_holds(centres, np.where(fin, d, np.inf), roots)[fin])


@pytest.mark.parametrize("pairs", [False, True])
def test_box_top_discs_hold_every_members_root(pairs):
    # analysis.polyring._box_top_discs: one disc per centre valid for every
    # polynomial of the box (coefficients within tdev of tc); members drawn
    # at the box's corners and inside, the box 1e-6..1e-2 wide (relative),
    # centres 1e-6..1e-1 off the centre polynomial's roots
    from analysis.polyring import _box_top_discs

    rng = np.random.default_rng(21)
    m = 400
    tc, rts = _clustered_quadratics(rng, m)
    tdev = np.abs(tc) * 10.0 ** rng.uniform(-6, -2, (m, 1))
    tdev[:, 0] = 0.0  # monic
    r0 = np.array([np.roots(c) for c in tc]).astype(complex)
    scale = np.abs(r0).max(axis=1, keepdims=True)
    centres = r0 + 10.0 ** rng.uniform(-6, -1, (m, 2)) * scale * np.exp(
        1j * rng.uniform(0, 6.3, (m, 2)))
    if pairs:  # real or conjugate pairs (the rows of polydelay._top2_discs)
        centres = _pair_centres(rng, rts)
    d, _ = _box_top_discs(tc, tdev, 2, centres.copy())
    fin = np.isfinite(d)
    assert fin.mean() > 0.8
    missed = 0
    for _ in range(8):
        sgn = rng.choice([-1.0, 1.0], (m, 3)) * rng.uniform(0.5, 1.0, (m, 3))
        mem = tc + sgn * tdev
        rm = np.array([np.roots(c) for c in mem]).astype(complex)
        h = _holds(centres, np.where(fin, d, np.inf), rm)
        missed += int((~h & fin).sum())
    assert missed == 0


def _monomial_step(rng, m, n):
    """``p = z^n - a`` and points ``z`` with ``a / z^n`` within 0.45 of 1
    (Newton's step ``|step| = |z| |1 - a / z^n| / n``: ``n |step| / |z| <
    0.45``, where :func:`_step_disc` applies): coefficients (m, 2), the
    points (m, 1), the roots (m, n)."""
    a = rng.uniform(0.5, 2.0, m) * rng.choice([-1.0, 1.0], m)
    w = 1.0 + 0.44 * np.sqrt(rng.uniform(0, 1, m)) * np.exp(1j * rng.uniform(0, 6.3, m))
    zn = a / w  # z^n
    k = rng.integers(0, n, m)
    z = np.abs(zn) ** (1.0 / n) * np.exp(1j * (np.angle(zn) + 2 * np.pi * k) / n)
    roots = np.abs(a)[:, None] ** (1.0 / n) * np.exp(
        1j * (np.angle(a + 0j)[:, None] + 2 * np.pi * np.arange(n)[None, :]) / n)
    cv = np.stack([np.ones(m), -a], axis=1)
    return cv, z[:, None], roots


def _newton_step_disc(cv, z, exps, n):
    """One Newton step ``z' = z - p/p'`` from ``z`` and
    :func:`analysis.polystab._step_disc`'s radius about ``z'`` (no
    coefficient error): ``(z', radius)``."""
    from analysis.polystab import _step_disc

    p, dp = _p_and_dp(z, cv, exps)
    step = p / dp
    a_z, a_s = np.abs(z), np.abs(step)
    S, dS = _p_and_dp(a_z, np.abs(cv), exps)
    return z - step, _step_disc(np.abs(dp), a_z, a_s, S.real, dS.real, n, 0.0)


@pytest.mark.parametrize("n", [3, 8, 20])
def test_step_disc_after_a_long_step_holds_a_root(n):
    # analysis.polystab._step_disc about z' = z - p/p' for steps up to
    # 0.45 |z| / n on z^n - a, where the bound of |p''| on the segment is
    # nearly attained (|p''| = n (n - 1) |z|^(n-2), the bound n (n - 1)
    # S(rho) / |z|^2 with S ~ 2 |z|^n): the disc, where finite, holds a root
    rng = np.random.default_rng(30 + n)
    m = 2000
    cv, z, roots = _monomial_step(rng, m, n)
    exps = np.array([n, 0])
    zn, e = _newton_step_disc(cv, z, exps, n)
    fin = np.isfinite(e[:, 0])
    assert fin.sum() > 100
    assert np.all(_holds(zn, e, roots)[fin])


def test_step_disc_after_a_long_step_on_random_polynomials():
    # as above on random monic polynomials (degree 6, coefficients of order
    # 1, companion roots as reference) from points 1e-3..0.3 of the modulus
    # off a root: finite discs hold a root
    from analysis.polystab import _companion_roots

    rng = np.random.default_rng(41)
    m, n = 1500, 6
    cv = np.concatenate([np.ones((m, 1)), rng.uniform(-1, 1, (m, n))], axis=1)
    exps = np.arange(n, -1, -1)
    roots = _companion_roots(cv, np.arange(n + 1), n)
    r0 = roots[np.arange(m), rng.integers(0, n, m)]
    z = (r0 + 10.0 ** rng.uniform(-3, -0.5, m) * np.maximum(np.abs(r0), 0.3)
         * np.exp(1j * rng.uniform(0, 6.3, m)))[:, None]
    zn, e = _newton_step_disc(cv, z, exps, n)
    fin = np.isfinite(e[:, 0])
    assert fin.sum() > 100
    assert np.all(_holds(zn, e, roots)[fin])


def _late_route(monkeypatch, pick, rho2=None):
    """path/human on a k_d line (the table route, core degree 47 > 16) with
    every cell sent past the table, the all-roots and the pair-cluster
    rescues to the late per-cell certificates
    (:func:`analysis.polychunk._late_certificates`), its iterate replaced
    by ``pick(roots)`` of the cell's companion roots, polished by Newton
    (a tight disc about that root); ``rho2``: the table's next radius (where
    the certificates put their circle, between it and the disc) replaced by
    it.  Returns ``(rho, n_fallback, rho_eigvals, tight)``."""
    import analysis.polycluster as pc
    import analysis.polyradius as pr
    from analysis import spectral
    from analysis.polycluster import _direct_discs

    kd = np.linspace(0.02, 0.3, 7)
    orig_chunk, orig_rescue = pr._dominant_chunk, pr._dominant_rescue

    def chunk(cs, b, fam, tab, *a, **k):
        r, ok, z, e, j = orig_chunk(cs, b, fam, tab, *a, **k)
        return r, np.zeros_like(ok), z, e, j

    tight = []

    def rescue(cs, b, z, e, j, fam, tab, *a, **k):
        r, ok, z, e = orig_rescue(cs, b, z, e, j, fam, tab, *a, **k)
        if rho2 is not None:  # (this map's table only)
            tab["rho2"] = np.full_like(tab["rho2"], rho2)
        nd, exps = fam["nd"], np.asarray(fam["exps"])
        m = z.size
        cv = np.column_stack([np.broadcast_to(c, (m,)) for c in cs])
        dense = np.zeros((m, nd + 1))
        dense[:, nd - exps] = cv
        zz = np.array([pick(np.roots(row)) for row in dense])[:, None]
        for _ in range(30):
            p, dp = _p_and_dp(zz, cv, exps)
            zz = zz - p / dp
        ee = _direct_discs(zz, cv, exps, nd, fam.get("crel", 0.0))[:, 0]
        tight.extend(2.0 * ee <= 1e-9 * np.maximum(1.0, np.abs(zz[:, 0])))
        zz = zz[:, 0]
        zz = np.where(zz.imag < 0, zz.conj(), zz)
        return np.abs(zz), np.zeros(m, dtype=bool), zz, ee

    def no_cluster(cv, exps, nd, crel, starts, *a, **k):
        m = cv.shape[0]
        return np.full(m, np.nan), np.full(m, np.nan + 0j), np.zeros(m, dtype=bool)

    monkeypatch.setattr(pr, "_dominant_chunk", chunk)
    monkeypatch.setattr(pr, "_dominant_rescue", rescue)
    monkeypatch.setattr(pc, "_cluster_radius", no_cluster)
    monkeypatch.setattr(pr, "_certified_radius",
                        lambda cv, *a, **k: (np.full(cv.shape[0], np.nan),
                                             np.zeros(cv.shape[0], dtype=bool)))
    rho, _, note, nfb = spectral._spectral_radius("path", "human", method="polynomial",
                                                  k_d=kd)
    assert note.startswith("certified dominant root (Newton + Schur-Cohn")
    monkeypatch.undo()
    ref, _ = spectral.loop_spectral_radius("path", "human", method="eigvals", k_d=kd)
    return rho, nfb, ref, tight


def _by_modulus(roots):
    """Roots sorted by modulus, largest first, one of each conjugate pair."""
    r = roots[roots.imag >= 0]
    return r[np.argsort(-np.abs(r))]


def test_late_certificates_decide_from_the_dominant_root(monkeypatch):
    # the late certificates (the argument principle on the cell's own
    # polynomial, core degree > 16) given the dominant root: they certify
    # the cells, to the eigenvalues of the closed-loop matrices (1e-9)
    rho, nfb, ref, tight = _late_route(monkeypatch, lambda r: _by_modulus(r)[0])
    assert tight and all(tight)
    assert nfb == 0
    np.testing.assert_allclose(rho, ref, rtol=0, atol=1e-9)


def test_late_certificates_refuse_a_non_dominant_root(monkeypatch):
    # given a converged root that is not the dominant one (the next modulus
    # below, tight disc), every late certificate must fail (a root outside
    # the circle that no disc holds): all cells fall back to eigenvalues.
    # With the table's next radius 0 the circles lie at 1/2 and 1/4 of the
    # disc's modulus, so that the count alone refuses (not the circle's
    # place)
    rho, nfb, ref, tight = _late_route(monkeypatch, lambda r: _by_modulus(r)[1], rho2=0.0)
    assert tight and all(tight)
    assert nfb == rho.size
    np.testing.assert_allclose(rho, ref, rtol=0, atol=1e-9)
