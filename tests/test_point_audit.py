"""Outcome tests of the design point's one-cell certificate
(analysis.polypoint, audit6): given wrong warm starts or unpolished
iterates, a certified radius is still within its tolerance of the true one
(or refused).  Each catches a mutant no other test caught: the all-roots
discs' disjointness, the count's q = 2 for a disc on the real axis, the
outer discs' disjointness, the discs' acceptance against the tolerance.

References: the roots of the same double coefficients in 50-digit mpmath.
"""

import mpmath
import numpy as np

from analysis import polypoint

TOL = 1e-9


def _mp_radius(coef):
    mpmath.mp.dps = 50
    return float(max(abs(r) for r in mpmath.polyroots([mpmath.mpf(float(c)) for c in coef],
                                                       maxsteps=400, extraprec=400)))


def _sparse(coef):
    cols = [j for j, c in enumerate(coef) if c != 0.0]
    return [float(coef[j]) for j in cols], cols, len(coef) - 1


def _check(coef, got):
    rho, ok = got
    if ok:  # accepted: within the tolerance of the 50-digit radius
        assert abs(rho - _mp_radius(coef)) <= 0.5 * TOL * max(1.0, rho)
    return ok


def test_all_roots_refuses_two_iterates_of_one_root(monkeypatch):
    coef = np.polymul([1.0, -0.5], [1.0, -0.9])      # roots 0.5, 0.9
    cv, cols, nd = _sparse(coef)
    monkeypatch.setattr(polypoint, "_starts_low", lambda cv, cols, nd: [0.5 + 0j, 0.5 + 0j])
    assert not _check(coef, polypoint.point_radius(cv, cols, nd, tol=TOL))


def _missing_outer():
    # degree 20: a real root 0.95 the starts miss, a real root 0.8, 18 roots of modulus 0.1
    tail = np.zeros(19)
    tail[0], tail[-1] = 1.0, -1e-18
    return np.polymul(np.polymul([1.0, -0.95], [1.0, -0.8]), tail)


def test_outer_certificate_with_the_largest_root_missed(monkeypatch):
    coef = _missing_outer()
    cv, cols, nd = _sparse(coef)
    assert nd == 20
    rho, ok = polypoint._outer_certificate([0.8 + 0j], cv, [nd - c for c in cols], nd,
                                           10.0 * (nd + 1) * np.finfo(float).eps, 0.0, TOL)
    assert not ok  # the count below 0.8 finds 18 zeros, not 19
    # two starts of the root 0.8 and one of 0.4 (17 roots of modulus 0.1):
    # the two discs of 0.8 are one root, so no count below 0.8 proves it
    tail = np.zeros(18)
    tail[0], tail[-1] = 1.0, -1e-17
    c3 = np.polymul(np.polymul(np.polymul([1.0, -0.95], [1.0, -0.8]), [1.0, -0.4]), tail)
    cv3, cols3, nd3 = _sparse(c3)
    rho, ok = polypoint._outer_certificate([0.8 + 0j, 0.8 + 1e-7j, 0.4 + 0j], cv3,
                                           [nd3 - c for c in cols3], nd3,
                                           10.0 * (nd3 + 1) * np.finfo(float).eps, 0.0, TOL)
    assert not ok or abs(rho - _mp_radius(c3)) <= 0.5 * TOL
    monkeypatch.setattr(polypoint, "_top_starts", lambda cv, cols, nd: [0.8 + 0j])
    _check(coef, polypoint.point_radius(cv, cols, nd, tol=TOL))   # the rescue, if taken


def test_unpolished_starts_are_not_accepted_beyond_the_tolerance(monkeypatch):
    monkeypatch.setattr(polypoint, "_polish", lambda z, cv, exps: complex(z))
    low = np.polymul([1.0, -0.5], [1.0, -0.9])
    monkeypatch.setattr(polypoint, "_starts_low",
                        lambda cv, cols, nd: [0.5 + 1e-4 + 0j, 0.9 + 1e-4 + 0j])
    cv, cols, nd = _sparse(low)
    assert not _check(low, polypoint.point_radius(cv, cols, nd, tol=TOL))
    coef = _missing_outer()
    cv, cols, nd = _sparse(coef)
    rho, ok = polypoint._outer_certificate([0.95 + 1e-4 + 0j], cv, [nd - c for c in cols],
                                           nd, 10.0 * (nd + 1) * np.finfo(float).eps, 0.0, TOL)
    assert not ok
