"""The rotation route's gain paths inside the zonotope evaluation's proof (audit16).

``analysis.robust_rotation``'s module docstring, items 7-10, bounds what the
gain paths (``_Arc``: phase and delay margins; ``_Sector``: the disk margin)
add to the disc test of ``analysis.robust_inner._inner``: the path's sag in
floats, the computed end gains, the sector's disc and vertices, the rows'
``t`` coverage under ``clip`` and the split midpoints.  References: mpmath at
50 digits and exact rationals (``fractions.Fraction``) from the same doubles;
the rows are formed by the code's own ``init``, ``clip``, ``ends`` and the
splits' arithmetic of ``_inner`` (``w -+ rw/2``; ``0.5 (t1 + t2)``) on its
grid (``_W0`` rows, up to ``_INNER_LEVELS`` levels).  The range check
``_route_derived`` is tested against the derivation's sum typed here.
"""

import math
import types
from fractions import Fraction

import mpmath
import numpy as np
import pytest

from analysis import robust_inner as ri
from analysis import robust_rotation as rr

U = 2.0 ** -53
L_ULP = 8
mp = mpmath.mp

#: gains (k_d 0.3 of the README, 0.08 of the paper, one above 1)
GAINS = (0.3 / 0.7, 0.08 / 0.92, 1.5)


def _arcs(g):
    """The paths the margins build: phase at the README's and the paper's
    brackets and the full circle; delay uncapped at the top (1.5 periods),
    capped (2.54, 6.149 periods)."""
    return [("phase", rr._phase_arc(g, math.radians(45.045)), math.radians(45.045)),
            ("phase", rr._phase_arc(g, math.radians(61.6319)), math.radians(61.6319)),
            ("circle", rr._phase_arc(g, math.pi), math.pi),
            ("delay", rr._delay_arc(g, 1.5), 1.5),
            ("delay", rr._delay_arc(g, 84.71e-3 / (10 / 300)), 84.71e-3 / (10 / 300)),
            ("delay", rr._delay_arc(g, 0.0204977 * 300), 0.0204977 * 300)]


def _grid():
    W = ri._W0
    rw0 = 0.5 * math.pi / W
    return (np.arange(W) + 0.5) * 2 * rw0, rw0


def _paths(path, rng, count, levels=ri._INNER_LEVELS, p_w=0.4):
    """Rows ``(w, rw, t1, t2)`` along random split sequences, as ``_inner``
    forms them: frequency splits ``w -+ 0.5 rw`` (probability ``p_w``) and
    gain splits at ``0.5 (t1 + t2)``, each followed by ``clip``; the rows
    ``clip`` drops end a path."""
    wg, rw0 = _grid()
    out = []
    for _ in range(count):
        i = int(rng.integers(wg.size))
        w, rw = wg[i:i + 1].copy(), np.array([rw0])
        t1, t2 = path.init(w, rw)
        out.append((w[0], rw[0], t1[0], t2[0]))
        for _ in range(int(rng.integers(1, levels + 1))):
            if rng.random() < p_w:
                h = 0.5 * rw
                w = w - h if rng.random() < 0.5 else w + h
                rw = h
            else:
                gm = 0.5 * (t1 + t2)
                t1, t2 = (t1, gm) if rng.random() < 0.5 else (gm, t2)
            t1, t2, need = path.clip(w, rw, t1, t2)
            if not need[0]:
                break
            out.append((w[0], rw[0], t1[0], t2[0]))
    return out


def _mpc(z):
    return mpmath.mpc(float(z.real), float(z.imag))


def _seg_dist(p, a, b):
    """Distance of the point ``p`` from the segment ``[a, b]`` (mpmath)."""
    ab = b - a
    n2 = abs(ab) ** 2
    if n2 == 0:
        return abs(p - a)
    s = mpmath.re((p - a) * mpmath.conj(ab)) / n2
    s = min(max(s, 0), 1)
    return abs(p - (a + s * ab))


def _tri_dist(p, v):
    """Distance of ``p`` from the triangle with vertices ``v`` (mpmath)."""
    def cross(a, b):
        return mpmath.re(a) * mpmath.im(b) - mpmath.im(a) * mpmath.re(b)

    s = [cross(v[(i + 1) % 3] - v[i], p - v[i]) for i in range(3)]
    if all(x >= 0 for x in s) or all(x <= 0 for x in s):
        return mpmath.mpf(0)
    return min(_seg_dist(p, v[i], v[(i + 1) % 3]) for i in range(3))


def test_arc_sag_and_ends_within_items_8_and_9():
    # sag: |sag - |g| (1 - cos(x/2))| <= 19.6 u |g| with x = t2 - t1 exact
    # (item 8, an absolute bound: the relative error of short arcs is large);
    # ends: |g_e - g e^{jt}| <= 17.1 u |g| (item 9); np.cos and np.exp(1j t)
    # within L ulp per part at these arguments (the assumption)
    rng = np.random.default_rng(16)
    worst_sag = worst_end = worst_rel = worst_ulp = 0.0
    n = 0
    with mp.workdps(50):
        for g in GAINS[1:]:
            for _, path, _ in _arcs(g):
                rows = _paths(path, rng, 5) + _paths(path, rng, 1, p_w=0.0)   # deepest arcs
                for w, rw, t1, t2 in rows:
                    e1, e2, sag = path.ends(np.array([t1]), np.array([t2]), None, None)
                    x = mpmath.mpf(t2) - mpmath.mpf(t1)
                    if float(t2 - t1) < math.pi:
                        ref = abs(g) * (1 - mpmath.cos(x / 2))
                        err = float(abs(mpmath.mpf(sag[0]) - ref))
                        worst_sag = max(worst_sag, err / (U * abs(g)))
                        if ref > 0:
                            worst_rel = max(worst_rel, err / float(ref))
                        c = np.cos(0.5 * (t2 - t1))
                        cr = mpmath.cos(mpmath.mpf(0.5 * (t2 - t1)))
                        worst_ulp = max(worst_ulp,
                                        float(abs(c - cr)) / float(np.spacing(float(cr))))
                    else:
                        assert sag[0] == 2 * abs(g)
                    for t, e in ((t1, e1[0]), (t2, e2[0])):
                        ex = g * mpmath.expj(mpmath.mpf(t))
                        worst_end = max(worst_end, float(abs(_mpc(e) - ex)) / (U * abs(g)))
                        z = np.exp(1j * np.array([t]))[0]
                        for part, ref_p in ((z.real, mpmath.cos(t)), (z.imag, mpmath.sin(t))):
                            if ref_p != 0:
                                worst_ulp = max(worst_ulp, float(abs(part - ref_p))
                                                / float(np.spacing(abs(float(ref_p)))))
                    n += 1
    print(f"{n} rows: sag {worst_sag:.2f} u|g| (bound 19.6), ends {worst_end:.2f} u|g| "
          f"(17.1), cos/exp {worst_ulp:.2f} ulp, largest relative sag error {worst_rel:.3g}")
    assert n > 300
    assert worst_ulp <= L_ULP
    assert worst_sag <= 19.6 and worst_end <= 17.1
    assert worst_sag > 0.1 and worst_end > 0.1    # the roundings are there
    assert worst_rel > 1e-3    # short arcs: the cancellation in 1 - cos is large relatively


def test_arc_rows_hold_the_path_within_sag_plus_the_bound():
    # items 7-10 together: every gain g e^{jt} of a row's t range (widened by
    # the coverage sliver D of item 10) lies within sag + E u |g| of the
    # segment of the computed ends (mpmath, dense t plus the midpoint); and
    # the rounding term is needed: some rows' path leaves sag alone
    rng = np.random.default_rng(160)
    over = 0
    worst = 0.0
    with mp.workdps(50):
        for g in GAINS[:2]:
            for kind, path, _ in _arcs(g):
                D = {"phase": 7.42, "circle": 2.2, "delay": 18.9}[kind] * U
                for w, rw, t1, t2 in _paths(path, rng, 2) + _paths(path, rng, 1, p_w=0.0):
                    e1, e2, sag = path.ends(np.array([t1]), np.array([t2]), None, None)
                    a, b = _mpc(e1[0]), _mpc(e2[0])
                    lo, hi = mpmath.mpf(t1) - D, mpmath.mpf(t2) + D
                    ts = [lo + (hi - lo) * j / 8 for j in range(9)]
                    dist = max(_seg_dist(g * mpmath.expj(t), a, b) for t in ts)
                    worst = max(worst, float((dist - mpmath.mpf(sag[0])) / (U * abs(g))))
                    over += dist > mpmath.mpf(sag[0])
                    assert dist <= mpmath.mpf(sag[0]) + path.e_path * U * abs(g), (kind, g, t1, t2)
    print(f"path beyond sag: {over} rows, at most {worst:.2f} u|g|")
    assert over > 0 and worst > 0.5


def _tree(path, starts, levels, rng):
    """Every live row of ``levels`` split rounds from the initial rows
    ``starts`` (each row split in frequency or in t at random, as ``_inner``
    may), with ``clip`` after each round."""
    wg, rw0 = _grid()
    w = wg[starts].copy()
    rw = np.full(w.shape, rw0)
    t1, t2 = path.init(w, rw)
    for _ in range(levels):
        sw = rng.random(w.size) < 0.5
        sg = ~sw
        h = 0.5 * rw[sw]
        gm = 0.5 * (t1[sg] + t2[sg])
        w = np.concatenate([w[sw] - h, w[sw] + h, w[sg], w[sg]])
        rw = np.concatenate([h, h, rw[sg], rw[sg]])
        t1, t2 = (np.concatenate([t1[sw], t1[sw], t1[sg], gm]),
                  np.concatenate([t2[sw], t2[sw], gm, t2[sg]]))
        t1, t2, need = path.clip(w, rw, t1, t2)
        w, rw, t1, t2 = w[need], rw[need], t1[need], t2[need]
    return w, rw, t1, t2


def _uncovered(rows, hi_exact, lo_exact, D, samples):
    """The sampled frequencies ``w'`` where the live rows leave part of
    ``[lo, hi*(w') - D]`` of ``t`` uncovered: the rows holding ``w'`` and
    those starting at most ``164 u`` above it (the gaps between rows' float
    ends go to the row above, item 10); exact (mpmath at 50 digits of the
    doubles)."""
    w, rw, t1, t2 = rows
    wl_f, wh_f = w - rw, w + rw   # a float prefilter, then the exact test
    bad = []
    for x in samples:
        xf = float(x)
        near = np.nonzero((wl_f <= xf + 1e-12) & (wh_f >= xf - 1e-12))[0]
        idx = [i for i in near if mpmath.mpf(w[i]) - mpmath.mpf(rw[i]) <= x + 164 * U
               and x <= mpmath.mpf(w[i]) + mpmath.mpf(rw[i])]
        iv = sorted((mpmath.mpf(t1[i]), mpmath.mpf(t2[i])) for i in idx)
        reach, top = lo_exact + D, hi_exact(x) - D
        for a, b in iv:
            if a > reach:
                break
            reach = max(reach, b)
        if reach < top:
            bad.append(x)
    return bad


class _ClipAtW(rr._Arc):
    """The mutant: rows clipped at ``hi(w)`` (their centre) instead of
    ``hi(w + rw)``."""

    def clip(self, w, rw, t1, t2):
        t2 = np.minimum(t2, self.hi_of_w(w))
        return t1, t2, t1 <= t2


def test_clip_keeps_every_t_of_the_path_within_the_sliver():
    # item 10: after frequency and t splits with clip (rows clip drops
    # included), the live rows at every sampled w' cover t in [lo, hi*(w') -
    # D], hi* the exact path (phase: radians of the degrees; delay: w' lower
    # / dt, capped at 2 pi), D = 7.42 u (phase), 18.9 u (delay); the mutant
    # that clips at w leaves most frequencies short
    rng = np.random.default_rng(1616)
    g = GAINS[0]
    starts = np.array([0, 63, 127])
    wg, rw0 = _grid()
    with mp.workdps(50):
        cases = []
        deg = 45.045
        phi = mpmath.mpf(deg) * mpmath.pi / 180
        cases.append((rr._phase_arc(g, math.radians(deg)), lambda x: phi, -phi, 7.42 * U, None))
        for s, dt in ((1.5 * (10 / 300), 10 / 300), (0.0204977, 1 / 300)):
            samples = s / dt
            ex = mpmath.mpf(s) / mpmath.mpf(dt)

            def hi_ex(x, ex=ex):
                return min(x * ex, 2 * mpmath.pi)
            mut = _ClipAtW(g, 0.0,
                           lambda w, sa=samples: np.minimum(np.asarray(w) * sa, 2 * math.pi),
                           slope=samples)
            cases.append((rr._delay_arc(g, samples), hi_ex, mpmath.mpf(0), 18.9 * U, mut))
        for path, hi_ex, lo_ex, D, mutant in cases:
            xs = []
            for i in starts:
                a = mpmath.mpf(wg[i]) - rw0
                xs += [a + 2 * rw0 * mpmath.mpf(j + 0.5) / 24 for j in range(24)]
            rows = _tree(path, starts, 8, np.random.default_rng(int(rng.integers(1 << 30))))
            assert _uncovered(rows, hi_ex, lo_ex, D, xs) == []
            if mutant is not None:
                rows = _tree(mutant, starts, 8, np.random.default_rng(7))
                assert len(_uncovered(rows, hi_ex, lo_ex, D, xs)) > 20


def test_split_midpoints_lie_in_the_row():
    # item 10: fl(0.5 fl(t1 + t2)) lies in [t1, t2] (exact rationals), so the
    # halves [t1, tm], [tm, t2] are the row
    rng = np.random.default_rng(61)
    n = 0
    for g in GAINS[:1]:
        for _, path, _ in _arcs(g):
            for w, rw, t1, t2 in _paths(path, rng, 20):
                tm = 0.5 * (np.array([t1]) + np.array([t2]))[0]
                assert Fraction(t1) <= Fraction(tm) <= Fraction(t2)
                n += 1
    # adversarial pairs: neighbours, opposite signs, subnormal sums
    for t1, t2 in ((1.0, np.nextafter(1.0, 2)), (-math.pi, math.pi), (-5e-324, 1e-323),
                   (np.nextafter(0, 1), np.nextafter(0, 1) * 3), (6.0, 2 * math.pi)):
        tm = 0.5 * (t1 + t2)
        assert Fraction(t1) <= Fraction(tm) <= Fraction(t2)
    assert n > 100


def test_sector_disc_vertices_and_sag_within_item_9():
    # the computed disc of alpha holds the exact one within 7 u hi (exact
    # rationals: lo = (2 - a)/(2 + a), hi = 1/lo); the vertices g (c + r e^)
    # within 10.5 u |g| hi of g (c + r e^{jt}), the centre within u |g| hi,
    # sag within 10.3 u |g| hi of |g| r (1 - cos(x/2)) (mpmath)
    rng = np.random.default_rng(1606)
    worst = dict(disc=0.0, vert=0.0, sag=0.0)
    with mp.workdps(50):
        for alpha in (0.59272 * 0.999, 0.5780, 1.0, 1.9 * 0.999, 1e-3, 0.3):
            a = Fraction(alpha)
            lo_x, hi_x = (2 - a) / (2 + a), (2 + a) / (2 - a)
            for g in GAINS:
                sec = rr._Sector(g, alpha)
                hi = float(hi_x)
                dc = (abs(Fraction(sec.c) - (lo_x + hi_x) / 2)
                      + abs(Fraction(sec.r) - (hi_x - lo_x) / 2))
                worst["disc"] = max(worst["disc"], float(dc) / (U * hi))
                for w, rw, t1, t2 in _paths(sec, rng, 4):
                    v1, v2, v0, sag = sec.ends(np.array([t1]), np.array([t2]), np.zeros(1), None)
                    c, r = mpmath.mpf(sec.c), mpmath.mpf(sec.r)
                    for t, v in ((t1, v1[0]), (t2, v2[0])):
                        ex = g * (c + r * mpmath.expj(mpmath.mpf(t)))
                        worst["vert"] = max(worst["vert"],
                                            float(abs(_mpc(v) - ex)) / (U * abs(g) * hi))
                    assert float(abs(_mpc(v0[0]) - g * c)) <= U * abs(g) * hi
                    x = mpmath.mpf(t2) - mpmath.mpf(t1)
                    if float(t2 - t1) < math.pi:
                        ref = abs(g) * r * (1 - mpmath.cos(x / 2))
                    else:
                        ref = abs(g) * r
                    worst["sag"] = max(worst["sag"], float(abs(mpmath.mpf(sag[0]) - ref))
                                       / (U * abs(g) * hi))
    print("sector:", {k: round(v, 3) for k, v in worst.items()})
    assert worst["disc"] <= 7 and worst["vert"] <= 10.5 and worst["sag"] <= 10.3
    assert worst["disc"] > 0 and worst["vert"] > 0.05


def test_sector_rows_hold_the_exact_disc_within_sag_plus_the_bound():
    # item 7 (the triangle plus disc claim) and 9-10 together: points of the
    # exact disc of alpha (centre c*, radius r*, exact rationals) at angles of
    # the row (widened by 2.2 u) lie within sag + 29 u |g| hi of the
    # triangle of the computed vertices (mpmath); with the sag at a quarter
    # angle (a mutant) they do not
    rng = np.random.default_rng(616)
    short = 0
    with mp.workdps(50):
        for alpha in (0.59272 * 0.999, 1.9 * 0.999):
            a = Fraction(alpha)
            lo_x, hi_x = (2 - a) / (2 + a), (2 + a) / (2 - a)
            cx = mpmath.mpf((lo_x + hi_x).numerator) / (2 * (lo_x + hi_x).denominator)
            rx = mpmath.mpf((hi_x - lo_x).numerator) / (2 * (hi_x - lo_x).denominator)
            for g in GAINS[:2]:
                sec = rr._Sector(g, alpha)
                bound = sec.e_path * U * sec.scale
                for w, rw, t1, t2 in _paths(sec, rng, 4, levels=12):
                    v1, v2, v0, sag = sec.ends(np.array([t1]), np.array([t2]), np.zeros(1), None)
                    tri = [_mpc(v0[0]), _mpc(v1[0]), _mpc(v2[0])]
                    lo, hi = mpmath.mpf(t1) - 2.2 * U, mpmath.mpf(t2) + 2.2 * U
                    far = mpmath.mpf(0)
                    for j in range(5):
                        t = lo + (hi - lo) * j / 4
                        for rho in (1, mpmath.mpf(0.75)):
                            far = max(far, _tri_dist(g * (cx + rho * rx * mpmath.expj(t)), tri))
                    assert far <= mpmath.mpf(sag[0]) + bound, (alpha, g, t1, t2)
                    if float(t2 - t1) < math.pi:
                        quarter = abs(g) * sec.r * (1 - math.cos(0.25 * (t2 - t1)))
                        short += far > quarter + bound
    assert short > 5


def _fam(K, d, n_alpha):
    return types.SimpleNamespace(k=np.arange(K, dtype=float), d=d, Ca=np.zeros((n_alpha, K)))


def _need(K, d, n_alpha, E, delay=False):
    """The derivation's sum (robust_rotation's docstring), typed here."""
    m = K - 1
    n_c = (n_alpha + 1) * K + 2
    return (117 + 3 * d + (90 + 0.03 * d) * m + (0.11 + 0.0004 * d) * m * m
            + 2 * E + n_c * (1 + 0.0123 * m) + d + 23 + (82 * m if delay else 0))


def test_route_derived_follows_the_sum():
    # the range check against the sum: m = 1 refused for every path, m = 2
    # for every delay arc; the package's families accepted; the
    # edge of n_alpha where the sum reaches 64 K^2 (K = 34, d = 4: the
    # lifted path with the human gain axis, n_alpha = 1001)
    g = GAINS[0]
    phase, delay_open, delay_capped = (rr._phase_arc(g, 1.0), rr._delay_arc(g, 1.5),
                                       rr._delay_arc(g, 2.54))
    assert (phase.e_path, delay_open.e_path, delay_capped.e_path) == (45, 221, 56)
    for K, d, na in ((2, 1, 2), (2, 8, 9)):
        for arc in (phase, delay_open, delay_capped, rr._Sector(g, 0.5)):
            assert not rr._route_derived(_fam(K, d, na), arc)[0]
    assert not rr._route_derived(_fam(3, 1, 2), delay_open)[0]
    assert not rr._route_derived(_fam(3, 1, 2), delay_capped)[0]
    assert _need(3, 1, 2, 56, delay=True) > 576 > _need(3, 1, 2, 45)
    assert rr._route_derived(_fam(3, 1, 2), phase)[0]
    for K, d, na in ((48, 1, 2), (48, 2, 3), (25, 3, 286), (49, 3, 286), (34, 4, 1001),
                     (79, 4, 1001), (49, 3, 4), (34, 4, 5)):
        for arc in (phase, delay_open, rr._Sector(g, 1.9 * 0.999)):
            assert rr._route_derived(_fam(K, d, na), arc) == (True, ""), (K, d, na)
    edge = max(n for n in range(1000, 3000) if _need(34, 4, n, 221, True) <= 64 * 34 ** 2)
    assert rr._route_derived(_fam(34, 4, edge), delay_open)[0]
    assert not rr._route_derived(_fam(34, 4, edge + 1), delay_open)[0]
    # the sector's scale: E |g| hi <= 16 K^2
    sec = rr._Sector(2.0e3, 1.9 * 0.999)
    assert 29 * sec.scale > 16 * 48 ** 2
    ok, why = rr._route_derived(_fam(48, 2, 3), sec)
    assert not ok and "sector" in why
    for bad in (-1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="samples"):
            rr._delay_arc(g, bad)


def test_certify_arc_outside_the_derived_range_proves_nothing():
    # the pure-mass tick loop's family (test_robust_rotation) on a path whose
    # rounding bound is pretended huge: no cell is run, nothing certified,
    # the reason given; the same path as built certifies
    from _families import T, pure_mass_tick_family

    _, _, fam = pure_mass_tick_family()
    g = 0.3 / 0.7
    arc = rr._phase_arc(g, math.radians(10.0))

    def margin_of(u):
        return rr._point_margins(fam, u, g, T)[0]

    arc.e_path = 1e12
    r = rr.certify_arc(fam, arc, margin_of, 10.0)
    assert not r["certified"] and r["cells"] == 0 and r["counter"] is None
    assert "not covered" in r["why"] and r["undecided"] == [{"arm_mass": (0.5, 1.0)}]
    arc.e_path = rr._E_PHASE
    r = rr.certify_arc(fam, arc, margin_of, 10.0)
    assert r["certified"] and r["cells"] >= 1 and r["why"] == ""


def test_cell_parts_refuses_terms_the_allowance_does_not_cover():
    # the sums over all n_alpha Chebyshev terms (robust_inner._cell_parts'
    # docstring, audit16): items 1-6 + ((n_alpha + 1) K + 2)(1 + 0.0123 m) + 1
    # <= 64 K^2 (typed here); at m = 1, d = 8 only degree 1 (9 terms) passes,
    # degree 2 (45 terms) is refused (the code before evaluated it); the
    # package's four-axis lifted family passes, a fifth axis would not
    from analysis.robust_family import NoFamily

    def need(K, d, n):
        m = K - 1
        return (117 + 3 * d + (90 + 0.03 * d) * m + (0.11 + 0.0004 * d) * m * m
                + ((n + 1) * K + 2) * (1 + 0.0123 * m) + 1)

    for K, d, n in ((2, 8, 9), (2, 8, 10), (2, 8, 45), (34, 4, 1001), (34, 5, 3003),
                    (25, 3, 286), (48, 2, 3), (3, 90, 91)):
        assert ri._allowance_derived(K, d, n) is (need(K, d, n) <= 64 * K * K), (K, d, n)
    assert ri._allowance_derived(2, 8, 9) and not ri._allowance_derived(2, 8, 45)
    assert ri._allowance_derived(34, 4, 1001) and not ri._allowance_derived(34, 5, 3003)
    assert ri._allowance_derived(2, 8) and not ri._allowance_derived(2, 9, 10)
    k = np.arange(2.0)
    Ta = np.ones((1, 45, 2))      # total degree <= 2 in 8 axes
    with pytest.raises(NoFamily, match="K=2, d=8, n_alpha=45"):
        ri._cell_parts(Ta, Ta, np.zeros((1, 2)), np.zeros((1, 2)), 8, k)
    cp = ri._cell_parts(Ta[:, :9], Ta[:, :9], np.zeros((1, 2)), np.zeros((1, 2)), 8, k)
    assert cp["rnd"].shape == (1,)


def test_refusal_reason_reaches_the_margins_and_their_note(monkeypatch):
    # a family and path outside the derived rounding: worst_margins proves
    # nothing and says why, and robust's note carries that reason (not
    # "sub-boxes undecided at the work bound", which names another cause)
    from _families import T, pure_mass_tick_family

    from analysis import robust

    d, box, fam = pure_mass_tick_family()
    proved = rr.worst_margins(fam, 0.3, T, which=("phase",))["phase"]
    assert proved["certified"] and proved["why"] == ""
    reason = "the gain path's rounding (items 7-10) is not covered (monkeypatched)"
    monkeypatch.setattr(rr, "_route_derived", lambda fam, arc: (False, reason))
    r = rr.worst_margins(fam, 0.3, T, which=("phase",))["phase"]
    assert not r["certified"] and r["lower"] is None and r["why"] == reason
    assert r["upper"] == proved["upper"]  # the sampled upper end stands
    out, why, _ = robust._certified_rotations("path", "human", d, ("arm_mass",), box,
                                              [None], 0.3, which=("phase",))
    assert out["phase_margin_deg"][0] is None and why == f"phase: {reason}"
    # two unproved margins: each one's reason (the code before kept the last)
    out, why, _ = robust._certified_rotations("path", "human", d, ("arm_mass",), box,
                                              [None], 0.3, which=("phase", "delay"))
    assert out["phase_margin_deg"][0] is None and out["delay_margin_s"][0] is None
    assert why == f"phase: {reason}; delay: {reason}"
    fams = [fam, fam]
    rc = rr.worst_margins_common(fams, 0.3, T, which=("phase",))["phase"]
    assert not rc["certified"] and rc["why"] == reason
