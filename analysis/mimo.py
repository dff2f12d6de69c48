r"""Stable gain sets and margins of ``m x m`` loops (issue 14, m > 1).

A fixture whose error components are coupled (a tube about a curve whose
frame turns, :mod:`symbolic.fixture_mimo`) has a loop ``L = g L_1`` with
``m`` inputs and outputs (``g = k_d / (1 - k_d)``): the closed loop
``A(g) = A - g B C`` is affine in ``g`` of rank ``m``, not rank one, and the
scalar D-decomposition of :func:`analysis.loops.loop_gain_intervals` does not
apply.

Stable gain sets (:func:`mimo_gain_intervals`)
----------------------------------------------
``det(zI - A + g B C) = det(zI - A) det(I + g G(z))``, ``G = C (zI - A)^{-1}
B``: a closed-loop root crosses the unit circle at ``e^{j w}`` for the real
gain ``g`` exactly when ``-1/g`` is an eigenvalue of ``G(e^{j w})`` (the
characteristic loci; at ``g = 0`` where ``A`` has a root on the circle).

* ``method="kronecker"`` (default up to 24 states): every crossing from the
  quadratic eigenvalue problem of ``A(g) \otimes A(g)``
  (:func:`analysis.loops.family_gain_intervals`, Stephanos' theorem):
  certified.
* ``method="structured"`` (default above 24 states): every crossing from
  the same Stephanos condition reduced by the family's rank to a standard
  eigenvalue problem of size ``2 n m + 2 m^2`` (:mod:`analysis.rankm`:
  Stein equations with one Schur form, ``O(n^3 (n m + m^2))``): certified
  like the Kronecker method.  Independent check: the crossings of the
  characteristic loci (below) on ``n_freq`` frequencies are added to the
  candidates, and the pieces must come out the same; if they do not (a
  crossing the structured problem missed), or a Stein residual exceeds
  1e-8, the result is ``certified=False`` and says why.
* ``method="loci"``: the characteristic loci on a frequency
  grid (``n_freq`` points in ``(0, pi]``), each locus tracked by assignment
  between neighbouring points, a crossing of the negative real axis refined
  by brentq on the imaginary part: a sampled search, ``certified=False``
  (a pair of crossings between two grid points can be missed; the result
  says so and gives the grid spacing).

Either way every sub-interval between candidates is decided by eigenvalues
at an interior point and every boundary is located again by brentq on the
spectral radius (the assembly of :mod:`analysis.loops`).  For the Kronecker
and structured methods a piece's test points, the candidates inside it and
its closed range ends are proved by the power/Stein certificate of the
closed-loop matrix (:func:`analysis.loop_sets._assemble_proved`,
:mod:`analysis.matrix_verdict`), and the radius one tolerance either side of
every interior end must be on its side of one beyond its rounding
(:func:`analysis.loop_sets._unresolved`); a point not proved makes the set
``certified=False`` with the reason first in ``note`` (a range end not
proved is left open and named).

Margins (:func:`mimo_margins`)
------------------------------
* loop at a time: channel ``i`` broken with the others closed (the SISO
  loop ``L_i = G_ii - G_i,~i (I + G_~i,~i)^{-1} G_~i,i`` as a state-space
  system), with the checked gain, phase and delay margins of
  :func:`analysis.loops.loop_margins` and its balanced disk margin;
* the multiloop balanced disk margin (Seiler, Packard and Gahinet 2020, "An
  introduction to disk margins", IEEE Control Systems 40(5), eqs. 10-13 and
  section "Multiloop disk margins"): simultaneous independent complex
  perturbations ``(1 + delta_i/2) / (1 - delta_i/2)`` of every channel,
  ``|delta_i| < alpha``, keep the loop stable for

  .. math::

      \alpha_{max} = 1 / \max_w \mu_\Delta\big(S(e^{jw}) - I/2\big),
      \qquad S - I/2 = (S - T)/2,

  ``S = (I + L)^{-1}``, ``T = I - S``, ``Delta`` diagonal complex.  For
  ``m <= 3`` scalar blocks ``mu`` equals its D-scaled upper bound
  ``inf_D sigma_max(D M D^{-1})`` (Packard and Doyle 1993, "The complex
  structured singular value", Automatica 29(1), section 9), minimised here
  over ``log D`` (convex) at every grid frequency and polished around the
  worst; above 3 channels it is an upper bound and the margin a lower
  bound (said in the result).  The disk-based gain margin is
  ``[(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]`` and the phase margin
  ``2 atan(alpha/2)``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field

import numpy as np

__all__ = ["DiskMargin", "MimoMargins", "disk_margin", "fixture_mimo_margins",
           "fixture_mimo_stable_kd_intervals", "loop_at_a_time", "mimo_gain_intervals",
           "mimo_margins"]

#: Largest state count for which :func:`mimo_gain_intervals` uses the
#: Kronecker method by default (that of :func:`analysis.loops.family_gain_intervals`).
KRONECKER_MAX_STATES = 24
_CHUNK = 256


# --------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------
def _as_mimo(L, name="L"):
    """``(A, B, C, D, dt)`` of a discrete-time square loop.

    python-control (~1 s to import) is looked up, not imported: a
    StateSpace or TransferFunction exists only once it has been imported,
    so a tuple ``(A, B, C, D[, dt])`` costs no import."""
    control = sys.modules.get("control")
    if control is not None and isinstance(L, (control.StateSpace,
                                              control.TransferFunction)):
        if not control.isdtime(L, strict=True):
            raise ValueError(f"{name} must be a discrete-time system (dt > 0), got dt={L.dt!r}")
        ss = control.ss(L)
        A, B, C, D = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C, ss.D))
        dt = float(ss.dt) if ss.dt is not True else 1.0
    elif isinstance(L, tuple) and len(L) in (4, 5):
        A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in L[:4])
        dt = float(L[4]) if len(L) == 5 else 1.0
    else:
        raise TypeError(f"{name} must be a python-control StateSpace/TransferFunction or "
                        f"a tuple (A, B, C, D[, dt]), got {type(L).__name__}")
    n, m = B.shape[0], B.shape[1]
    if A.shape != (n, n) or C.shape != (m, n) or D.shape != (m, m):
        raise ValueError(f"{name} must be a square loop: A {A.shape}, B {B.shape}, "
                         f"C {C.shape}, D {D.shape} (allowed: n x n, n x m, m x n, m x m)")
    if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
        raise ValueError(f"{name} has entries that are not finite")
    if np.any(D != 0):
        raise ValueError(f"{name} has a feedthrough D != 0 (allowed: strictly proper "
                         "loops; the fixture loops have D = 0)")
    if not dt > 0:
        raise ValueError(f"dt={dt!r} must be > 0 (s)")
    return A, B, C, D, dt


class _Response:
    """``G(e^{j theta}) = C (e^{j theta} I - A)^{-1} B`` at many frequencies.

    ``A`` is reduced once to upper Hessenberg form ``H = Q' A Q``
    (:func:`scipy.linalg.hessenberg`); each ``(zI - H) X = Q' B`` is solved
    by Gaussian elimination with partial pivoting between neighbouring rows
    (the only pivots a Hessenberg matrix needs), vectorised over the
    frequencies: ``O(n^2)`` per frequency instead of ``O(n^3)``.
    """

    def __init__(self, A, B, C):
        from scipy.linalg import hessenberg

        H, Q = hessenberg(A, calc_q=True)
        self.H, self.B, self.C = H, Q.T @ B, C @ Q

    def __call__(self, theta):
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        H, B, C = self.H, self.B, self.C
        n, m = B.shape
        out = np.empty((theta.size, C.shape[0], m), dtype=complex)
        if n == 0:
            out[...] = 0.0
            return out
        for i0 in range(0, theta.size, _CHUNK):
            z = np.exp(1j * theta[i0:i0 + _CHUNK])
            M = -np.broadcast_to(H.astype(complex), (z.size, n, n)).copy()
            idx = np.arange(n)
            M[:, idx, idx] += z[:, None]
            R = np.broadcast_to(B.astype(complex), (z.size, n, m)).copy()
            for k in range(n - 1):
                swap = np.abs(M[:, k + 1, k]) > np.abs(M[:, k, k])
                if np.any(swap):
                    s = np.nonzero(swap)[0]
                    M[s, k, k:], M[s, k + 1, k:] = M[s, k + 1, k:].copy(), M[s, k, k:].copy()
                    R[s, k], R[s, k + 1] = R[s, k + 1].copy(), R[s, k].copy()
                with np.errstate(divide="ignore", invalid="ignore"):
                    f = M[:, k + 1, k] / M[:, k, k]
                M[:, k + 1, k:] -= f[:, None] * M[:, k, k:]
                R[:, k + 1] -= f[:, None] * R[:, k]
            X = np.empty_like(R)
            with np.errstate(divide="ignore", invalid="ignore"):
                for k in range(n - 1, -1, -1):
                    acc = R[:, k] - np.einsum("kj,kjm->km", M[:, k, k + 1:], X[:, k + 1:])
                    X[:, k] = acc / M[:, k, k][:, None]
            out[i0:i0 + _CHUNK] = np.einsum("ij,kjm->kim", C, X)
        return out


def _response(A, B, C, theta):
    """``G(e^{j theta})``, shape (K, m, m) (:class:`_Response`)."""
    return _Response(A, B, C)(theta)


def _rho_fn(A, BC):
    from ._common import _spectral_radius

    def rho(k):
        k = np.atleast_1d(np.asarray(k, dtype=float))
        with np.errstate(all="ignore"):
            Ms = A[None] - k[:, None, None] * BC[None]
        bad = ~np.all(np.isfinite(Ms), axis=(1, 2))
        out = np.full(k.shape, np.inf)
        if np.any(~bad):
            out[~bad] = _spectral_radius(Ms[~bad])
        return out
    return rho


# --------------------------------------------------------------------------
# stable gain sets
# --------------------------------------------------------------------------
def _loci_candidates(A, B, C, n_freq):
    """Gains ``-1/lambda`` where a characteristic locus crosses the negative
    real axis (module docstring), from a grid of ``n_freq`` frequencies."""
    from scipy.optimize import brentq

    from .rootlocus import _continuous_order

    theta = np.linspace(0.0, math.pi, n_freq + 1)[1:]
    resp = _Response(A, B, C)
    G = resp(theta)
    lam = _continuous_order(np.linalg.eigvals(G))
    cands = []
    # z = -1 (theta = pi): G is real there, its real negative eigenvalues
    end = lam[-1]
    for x in end[(np.abs(end.imag) <= 1e-9 * np.abs(end)) & (end.real < 0)]:
        cands.append(-1.0 / x.real)
    # z = +1 when A has no root there
    if np.min(np.abs(np.linalg.eigvals(A) - 1.0)) > 1e-9:
        G1 = (C @ np.linalg.solve(np.eye(A.shape[0]) - A, B)).real
        for x in np.linalg.eigvals(G1):
            if abs(x.imag) <= 1e-9 * abs(x) and x.real < 0:
                cands.append(-1.0 / x.real)
    im = lam.imag
    for j in range(lam.shape[1]):
        s = np.sign(im[:, j])
        idx = np.nonzero(s[:-1] * s[1:] < 0)[0]
        for i in idx:
            if not (lam[i, j].real < 0 or lam[i + 1, j].real < 0):
                continue
            t0, t1 = theta[i], theta[i + 1]
            ref = lam[i, j]

            def h(t, ref=ref):
                ev = np.linalg.eigvals(resp(t)[0])
                return float(ev[np.argmin(np.abs(ev - ref))].imag)
            try:
                t = brentq(h, t0, t1, xtol=1e-14, maxiter=200)
                ev = np.linalg.eigvals(resp(t)[0])
                x = ev[np.argmin(np.abs(ev - ref))]
            except ValueError:  # the nearest eigenvalue switched: the grid value
                w = im[i, j] / (im[i, j] - im[i + 1, j])
                x = lam[i, j] + w * (lam[i + 1, j] - lam[i, j])
            if x.real < 0:
                cands.append(-1.0 / x.real)
    return cands, math.pi / n_freq


def mimo_gain_intervals(L, bounds=(0.0, math.inf), *, method="auto", n_freq=4096):
    """Every interval of the scalar gain ``k`` for which the unit negative
    feedback of ``k L`` (an ``m x m`` discrete-time loop) is stable.

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction or tuple
        Square, strictly proper, discrete-time loop; or ``(A, B, C, D[, dt])``.
    bounds : (float, float), optional
        Range of ``k``.
    method : {"auto", "kronecker", "structured", "loci"}
        Module docstring; ``"auto"``: Kronecker up to
        :data:`KRONECKER_MAX_STATES` states, else structured.
    n_freq : int, optional
        Grid of the loci method and of the structured method's loci check
        (frequencies in ``(0, pi]`` rad/sample), 16 to 200 000.

    Returns
    -------
    analysis.stability.StableSet
        ``parameter = "k"``; ``certified`` False for the loci method, with
        ``resolution`` its grid spacing (rad/sample), and for a structured
        result its loci check contradicts (said in ``note``).

    Raises
    ------
    TypeError, ValueError
        For a loop that is not square, discrete, strictly proper and finite,
        bad bounds, method or grid.

    Examples
    --------
    ``L = 0.5/(z - 1) R(60 deg)`` (a rotation couples the two channels) closes
    to the roots ``1 - 0.5 k e^{+-j pi/3}``: stable for ``0 < k < 2``
    (``|1 - 0.5 k e^{j pi/3}| = 1`` at ``k = 4 cos(pi/3)``).

    >>> c, s = math.cos(math.pi / 3), math.sin(math.pi / 3)
    >>> R = np.array([[c, -s], [s, c]])
    >>> st = mimo_gain_intervals((np.eye(2), 0.5 * R, np.eye(2), np.zeros((2, 2))))
    >>> [(round(a, 9), round(b, 9)) for a, b in st.intervals], st.certified
    ([(0.0, 2.0)], True)
    """
    from .loops import _NOTE, _TOL, _assemble, _check_bounds, family_gain_intervals
    from .stability import Crossing, StableSet

    A, B, C, _, dt = _as_mimo(L)
    lo, hi = _check_bounds(bounds)
    if method not in ("auto", "kronecker", "structured", "loci"):
        raise ValueError(f"method={method!r} is not one of ('auto', 'kronecker', "
                         "'structured', 'loci')")
    n_freq = int(n_freq)
    if not 16 <= n_freq <= 200_000:
        raise ValueError(f"n_freq={n_freq} is outside [16, 200000]")
    n = A.shape[0]
    BC = B @ C
    if method == "kronecker" or (method == "auto" and n <= KRONECKER_MAX_STATES):
        st = family_gain_intervals((A, -BC), bounds=(lo, hi), dt=dt)
        return dataclasses.replace(st, design={"loop": f"{C.shape[0]} x {B.shape[1]}, "
                                               f"{n} states"})
    rho = _rho_fn(A, BC)
    scale = max(1.0, abs(lo), abs(hi) if math.isfinite(hi) else 1.0)

    def in_range(xs):
        return {float(x) for x in xs if lo < x and (x < hi or math.isinf(hi))} \
            | ({0.0} if lo < 0.0 < hi else set())
    if method in ("auto", "structured"):
        return _structured(A, B, C, dt, lo, hi, rho, scale, in_range, n_freq)
    cands, res = _loci_candidates(A, B, C, n_freq)
    cands = sorted(in_range(cands))
    pieces, closed, diffs = _assemble(cands, lo, hi, rho, scale)
    crossings = []
    for b in sorted({e for p in pieces for e in p if e not in (lo, hi)}):
        lam_b = np.linalg.eigvals(A - b * BC)
        zc = lam_b[np.argmax(np.abs(lam_b))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        crossings.append(Crossing(value=b, frequency=abs(np.angle(zc)) / dt, z=zc,
                                  boundary=True))
    note = (f"NOT certified: crossings searched on the characteristic loci at {n_freq} "
            f"frequencies (spacing {res:.3g} rad/sample; two crossings between grid points "
            f"can be missed); " + _NOTE.split("; ", 1)[1])
    return StableSet(parameter="k", intervals=tuple(pieces), method="characteristic-loci",
                     tolerance=_TOL, crossings=tuple(crossings), bounds=(lo, hi), dt=dt,
                     design={"loop": f"{C.shape[0]} x {B.shape[1]}, {n} states"},
                     closed=tuple(closed), certified=False, resolution=res, note=note,
                     grid_size=n_freq, confirm_max_diff=max(diffs) if diffs else math.nan)


def _boundary_crossings(A, BC, pieces, lo, hi, dt):
    from .stability import Crossing

    out = []
    for b in sorted({e for p in pieces for e in p if e not in (lo, hi)}):
        lam_b = np.linalg.eigvals(A - b * BC)
        zc = lam_b[np.argmax(np.abs(lam_b))]
        zc = complex(zc.real, abs(zc.imag)) / abs(zc)
        out.append(Crossing(value=b, frequency=abs(np.angle(zc)) / dt, z=zc,
                            boundary=True))
    return tuple(out)


def _same_pieces(p1, p2):
    return len(p1) == len(p2) and all(
        abs(a1 - a2) <= 1e-9 * max(1.0, abs(a1)) and
        (b1 == b2 or abs(b1 - b2) <= 1e-9 * max(1.0, abs(b1)))
        for (a1, b1), (a2, b2) in zip(p1, p2))


def _structured(A, B, C, dt, lo, hi, rho, scale, in_range, n_freq):
    """The structured method (module docstring) with its loci check."""
    from .loop_sets import _assemble_proved, _unproved_note
    from .loops import _NOTE, _TOL, _assemble
    from .rankm import polish, rank_m_crossings
    from .stability import StableSet

    BC = B @ C

    def matrix_of(k):
        return A - k * BC
    cands, info = rank_m_crossings(A, B, C, (lo, hi), scale=scale)
    cands = sorted(in_range(polish(cands, rho)))
    pieces, closed, diffs, unproved = _assemble_proved(cands, lo, hi, rho, scale, matrix_of)
    loci, res = _loci_candidates(A, B, C, n_freq)
    extra = sorted(in_range(loci) - set(cands))
    pieces2, _, _ = _assemble(sorted(set(cands) | set(extra)), lo, hi, rho, scale)
    agree = _same_pieces(pieces, pieces2)
    ok = agree and info["stein_residual"] <= 1e-8
    n = A.shape[0]
    how = (f"every unit-circle crossing from the rank-{B.shape[1]} Stephanos condition "
           f"reduced to a {info['size']}-dimensional eigenvalue problem (analysis.rankm; "
           f"reference gain {info['g0']:.4g}, root separation {info['separation']:.2g}, "
           f"Stein residual {info['stein_residual']:.1e}); checked against the "
           f"characteristic loci at {n_freq} frequencies")
    if ok:
        note = how + " (same pieces); " + _NOTE.split("; ", 1)[1]
    elif not agree:
        note = (f"NOT certified: {how}: the loci give the pieces {pieces2} against "
                f"{pieces} (a crossing the structured problem missed); the pieces "
                "with the loci's crossings are reported")
        pieces, closed, diffs, unproved = _assemble_proved(
            sorted(set(cands) | set(extra)), lo, hi, rho, scale, matrix_of)
    else:
        note = (f"NOT certified: {how}: a Stein residual above 1e-8 (an ill-conditioned "
                "reference)")
    # the pieces' test points (middle, quarters, far points: power/Stein
    # certificate) and the radius one tolerance either side of every interior
    # end, as for the Kronecker method (analysis.loop_sets._unresolved; audit12:
    # a tangency at k = 2 of an exact 2 x 2 family, |z| = 1 there, missed by the
    # reduced problem's candidates 3e-7 away, was inside a certified piece)
    from .loop_sets import _resolution_note, _unresolved

    bad = _unresolved(matrix_of, pieces, lo, hi, scale)
    if bad is not None:
        note = _resolution_note(bad) + note
    # the test points, candidates inside pieces and closed range ends
    # _assemble_proved could not prove (audit12)
    note = _unproved_note(unproved) + note
    if bad is None and any(u[2] != "range end" for u in unproved):
        bad = "unproved"
    return StableSet(parameter="k", intervals=tuple(pieces), method="structured",
                     tolerance=_TOL, crossings=_boundary_crossings(A, B @ C, pieces, lo,
                                                                   hi, dt),
                     bounds=(lo, hi), dt=dt,
                     design={"loop": f"{C.shape[0]} x {B.shape[1]}, {n} states"},
                     closed=tuple(closed), certified=ok and bad is None, note=note,
                     resolution=None if ok else res, grid_size=n_freq,
                     confirm_max_diff=max(diffs) if diffs else math.nan)


def _fixture_loop(fixture, user, keywords, k_d):
    from symbolic.fixture_mimo import fixture_mimo_arrays

    for bad in ("k_d", "kind"):
        if bad in keywords:
            raise ValueError(f"{bad}= is not a keyword here (the k_d set is over every k_d "
                             "in [0, 1); the loop kind is fixed)")
    return fixture_mimo_arrays(fixture, user, kind="loop", k_d=k_d, **keywords)


def fixture_mimo_stable_kd_intervals(fixture, user="perfect", *, method="auto",
                                     n_freq=4096, **keywords):
    """Every interval of ``k_d`` in ``[0, 1)`` on which a fixture's ``m x m``
    loop (:func:`symbolic.fixture_mimo.fixture_mimo_arrays`) is stable.

    The loop is ``g L_1`` (checked at a second ``k_d``); the set of ``g``
    from :func:`mimo_gain_intervals` maps to ``k_d = g / (1 + g)``.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    method, n_freq
        As :func:`mimo_gain_intervals`.
    **keywords
        The plant keywords of :func:`symbolic.fixture_mimo.fixture_mimo_arrays`
        except ``k_d`` and ``kind`` (scalars).

    Returns
    -------
    analysis.stability.StableSet
    """
    from .fixture_stability import _to_kd

    pa1 = _fixture_loop(fixture, user, keywords, 0.5)
    pa2 = _fixture_loop(fixture, user, keywords, 0.2)
    for name in ("A", "C"):
        if not np.allclose(getattr(pa2, name), getattr(pa1, name), rtol=1e-12, atol=0):
            raise ValueError(f"fixture {fixture.name!r}: the loop's {name} depends on k_d")
    if not np.allclose(pa2.B, 0.25 * pa1.B, rtol=1e-12, atol=1e-300):
        raise ValueError(f"fixture {fixture.name!r}: the loop is not linear in g")
    # the matrices themselves (a python-control StateSpace of them gave the
    # same arrays through _as_mimo, and cost its import)
    L1 = (pa1.A, pa1.B, pa1.C, pa1.D, pa1.dt)
    st = mimo_gain_intervals(L1, bounds=(0.0, math.inf), method=method, n_freq=n_freq)
    intervals = tuple((_to_kd(a), _to_kd(b)) for a, b in st.intervals)
    crossings = tuple(dataclasses.replace(x, value=_to_kd(x.value)) for x in st.crossings)
    design = dict(fixture=repr(fixture), user=user, **keywords)
    out = dataclasses.replace(
        st, parameter="k_d", intervals=intervals, crossings=crossings, bounds=(0.0, 1.0),
        design=design,
        note=st.note + "; mapped from g = k_d / (1 - k_d) (the loop is g L_1, checked)")
    if not st.certified:
        return out
    # the frame's turn in the rotation factors / per-tick matrices as computed
    # (audit6, audit7; audit9: this route had no check): the stable sets' guard
    from .stability import _design
    from .stability.intervals import _with_rotation_check

    full = _design(fixture, user, {k: v for k, v in keywords.items()
                                   if k not in ("sigma", "transport")},
                   func="fixture_mimo_stable_kd_intervals", exclude=("k_d",))
    full.update({k: keywords[k] for k in ("sigma", "transport") if k in keywords})
    return _with_rotation_check(out, fixture, user, full)


# --------------------------------------------------------------------------
# disk margins
# --------------------------------------------------------------------------
def _sv_scaled(M, x):
    """``sigma_max(D M D^-1)``, ``D = diag(exp([0, x]))``."""
    d = np.exp(np.concatenate([[0.0], np.atleast_1d(x)]))
    return float(np.linalg.norm((d[:, None] * M) / d[None, :], 2))


def _osborne(M, sweeps=8):
    """Balanced upper bounds ``sigma_max(D M D^-1)`` for a stack ``M``
    (K, m, m), ``D`` from Osborne sweeps on ``|M|`` (log ``d`` clipped to
    +-40): a cheap bound for pruning, at least ``mu``."""
    K, m, _ = M.shape
    x = np.zeros((K, m))
    a = np.abs(M)
    off = ~np.eye(m, dtype=bool)
    for _ in range(sweeps):
        for i in range(m):
            S = a * np.exp(x[:, :, None] - x[:, None, :])
            r = np.sum(np.where(off, S, 0.0)[:, i, :], axis=1)
            c = np.sum(np.where(off, S, 0.0)[:, :, i], axis=1)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = 0.5 * np.log(np.where((r > 0) & (c > 0), c / r,
                                             np.where(c > 0, np.inf, np.where(r > 0, 0.0, 1.0))))
            step = np.where(np.isfinite(step), step, np.where(c > 0, 40.0, -40.0))
            step = np.where((r == 0) & (c == 0), 0.0, step)
            x[:, i] = np.clip(x[:, i] + step, -40.0, 40.0)
    x -= x[:, :1]
    d = np.exp(x)
    return np.linalg.norm(d[:, :, None] * M / d[:, None, :], 2, axis=(1, 2)), x[:, 1:]


def _mu_upper(M, x0=None):
    """``inf_D sigma_max(D M D^{-1})`` over positive diagonal ``D`` (``d_0 = 1``);
    exact ``mu`` for ``m <= 3`` (module docstring).  ``log d`` is searched
    in [-40, 40] (Brent for ``m = 2``, Nelder-Mead from ``x0`` above)."""
    from scipy.optimize import minimize, minimize_scalar

    m = M.shape[0]
    if m == 1:
        return abs(complex(M[0, 0]))
    s0 = _sv_scaled(M, np.zeros(m - 1))
    if m == 2:
        r = minimize_scalar(lambda t: _sv_scaled(M, t), bounds=(-40.0, 40.0),
                            method="bounded", options=dict(xatol=1e-10))
        best = float(r.fun)
        if x0 is not None:
            best = min(best, _sv_scaled(M, x0))
        return min(best, s0)
    x0 = np.zeros(m - 1) if x0 is None else np.asarray(x0, dtype=float)
    res = minimize(lambda x: _sv_scaled(M, np.clip(x, -40, 40)), x0, method="Nelder-Mead",
                   options=dict(xatol=1e-10, fatol=1e-13 * max(s0, 1e-300), maxiter=4000))
    return min(float(res.fun), s0, _sv_scaled(M, x0))


@dataclass(frozen=True)
class DiskMargin:
    """Balanced (skew 0) disk margin of a square loop.

    Attributes
    ----------
    alpha : float or None
        Disk margin: perturbations ``(1 + delta/2)/(1 - delta/2)``,
        ``|delta| < alpha``, keep the closed loop stable (simultaneously and
        independently in every channel for ``m > 1``); None when the closed
        loop is unstable; inf when no frequency limits it.
    gain_margin : (float, float) or None
        ``((2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha))``.
    phase_margin_deg : float or None
        ``2 atan(alpha/2)`` (deg).
    frequency : float
        Where ``mu(S - I/2)`` peaks (rad/s).
    peak : float
        That peak ``1/alpha``.
    exact : bool
        True when ``mu`` equals its D-scaled bound (``m <= 3``); else
        ``alpha`` is a lower bound.
    n_freq : int
        Grid size before the polishing.
    """

    alpha: float | None
    gain_margin: tuple | None
    phase_margin_deg: float | None
    frequency: float
    peak: float
    exact: bool
    n_freq: int

    def to_dict(self):
        """JSON-ready dict; inf and nan become None."""
        from .margins import _json_ready

        return _json_ready(dataclasses.asdict(self))


def _disk_from_alpha(alpha):
    if alpha is None:
        return None, None
    if math.isinf(alpha):
        return (0.0, math.inf), 180.0
    lo = (2 - alpha) / (2 + alpha) if alpha < 2 else 0.0
    hi = (2 + alpha) / (2 - alpha) if alpha < 2 else math.inf
    return (lo, hi), math.degrees(2 * math.atan(alpha / 2))


def disk_margin(L, *, n_freq=2048):
    """Balanced disk margin ``alpha = 1 / max_w mu(S - I/2)`` (module docstring).

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction or tuple
        Square, strictly proper, discrete-time loop (unit negative feedback).
    n_freq : int, optional
        Frequencies in ``[0, pi]`` rad/sample (16 to 200 000); the worst is
        polished by a bounded scalar search between its neighbours.

    Returns
    -------
    DiskMargin

    Examples
    --------
    ``L = g/(z - 1)``: ``max |S - T| = (2 + g)/(2 - g)`` at ``z = -1``, so
    ``alpha = 2 (2 - g)/(2 + g)`` and the disk gain margin's upper end is
    ``2/g``, the exact gain margin.

    >>> dm = disk_margin((np.eye(1), 0.5 * np.eye(1), np.eye(1), np.zeros((1, 1))))
    >>> round(dm.alpha, 9), round(dm.gain_margin[1], 9)
    (1.2, 4.0)
    """
    from scipy.optimize import minimize_scalar

    A, B, C, _, dt = _as_mimo(L)
    n_freq = int(n_freq)
    if not 16 <= n_freq <= 200_000:
        raise ValueError(f"n_freq={n_freq} is outside [16, 200000]")
    m = B.shape[1]
    exact = m <= 3
    rho = float(_rho_fn(A, B @ C)(1.0)[0])
    if not rho < 1.0:
        return DiskMargin(None, None, None, math.nan, math.inf, exact, n_freq)
    Acl = A - B @ C
    eye_m = np.eye(m)

    resp = _Response(Acl, B, C)

    def mats(t):
        # S - I/2 = I/2 - C (zI - Acl)^{-1} B  (S at the loop input)
        return 0.5 * eye_m - resp(t)

    def mu(t):
        return _mu_upper(mats(t)[0])
    theta = np.linspace(0.0, math.pi, n_freq)
    M = mats(theta)
    upper, xs = _osborne(M) if m > 1 else (np.abs(M[:, 0, 0]), None)
    lower = np.max(np.abs(np.linalg.eigvals(M)), axis=1)  # rho(M) <= mu(M)
    vals = lower.copy()
    best = float(np.max(lower))
    # the D-scaled bound only where the balanced bound could beat the best so far
    for i in np.argsort(-upper):
        if upper[i] <= best * (1 + 1e-12):
            break
        vals[i] = _mu_upper(M[i], xs[i]) if m > 1 else upper[i]
        best = max(best, float(vals[i]))
    i = int(np.argmax(vals))
    best_t, best = float(theta[i]), float(vals[i])
    a, b = theta[max(i - 1, 0)], theta[min(i + 1, n_freq - 1)]
    if b > a:
        r = minimize_scalar(lambda t: -mu(t), bounds=(a, b), method="bounded",
                            options=dict(xatol=1e-12))
        if -r.fun > best:
            best_t, best = float(r.x), float(-r.fun)
    alpha = math.inf if best <= 0 else 1.0 / best
    gm, pm = _disk_from_alpha(alpha)
    return DiskMargin(alpha, gm, pm, best_t / dt, best, exact, n_freq)


# --------------------------------------------------------------------------
# loop at a time, and all margins together
# --------------------------------------------------------------------------
def loop_at_a_time(L):
    """The SISO loops of channel ``i`` broken, the others closed.

    Returns
    -------
    list of control.StateSpace
        ``L_i`` with state matrix ``A - B_~i C_~i`` (the other channels'
        unit negative feedback), input ``B_i``, output ``C_i``.
    """
    import control

    A, B, C, _, dt = _as_mimo(L)
    m = B.shape[1]
    out = []
    for i in range(m):
        oth = [j for j in range(m) if j != i]
        Ai = A - B[:, oth] @ C[oth, :]
        out.append(control.ss(Ai, B[:, [i]], C[[i], :], np.zeros((1, 1)), dt))
    return out


@dataclass(frozen=True)
class MimoMargins:
    """Margins of a square loop (module docstring).

    Attributes
    ----------
    stable : bool
        Closed loop (unit negative feedback) asymptotically stable.
    spectral_radius : float
    loop_at_a_time : tuple of analysis.loops.LoopMargins
        Channel ``i`` broken, the others closed: gain (every crossover,
        ``z = -1`` included), phase and delay margins, eigenvalue-checked.
    loop_at_a_time_disk : tuple of DiskMargin
        The balanced disk margin of each of those SISO loops.
    disk : DiskMargin
        The multiloop balanced disk margin (all channels at once).
    gain_margin, phase_margin_deg, delay_margin_s : float or None
        The smallest loop-at-a-time figures (None when unstable; ``note``).
    dt : float
    note : str
    common : analysis.mimo_common.CommonMargins or None
        Every channel rotated (delayed) by the same amount at once; its
        phase margin can be below every loop-at-a-time one.
    """

    stable: bool
    spectral_radius: float
    loop_at_a_time: tuple
    loop_at_a_time_disk: tuple
    disk: DiskMargin
    gain_margin: float | None
    phase_margin_deg: float | None
    delay_margin_s: float | None
    dt: float
    note: str = ""
    design: dict = field(default_factory=dict, compare=False)
    common: object = field(default=None, compare=False)

    def to_dict(self):
        """JSON-ready dict; inf and nan become None."""
        from .margins import _json_ready

        d = {k: getattr(self, k) for k in ("stable", "spectral_radius", "gain_margin",
                                           "phase_margin_deg", "delay_margin_s", "dt",
                                           "note", "design")}
        d["loop_at_a_time"] = [x.to_dict() for x in self.loop_at_a_time]
        d["loop_at_a_time_disk"] = [x.to_dict() for x in self.loop_at_a_time_disk]
        d["disk"] = self.disk.to_dict()
        if self.common is not None:
            d["common"] = self.common.to_dict()
        return _json_ready(d)

    def describe(self):
        """A few lines of text (UNSTABLE first when unstable)."""
        if not self.stable:
            return f"UNSTABLE: spectral radius {self.spectral_radius:.6g}"
        lines = [f"stable (spectral radius {self.spectral_radius:.6g})"]
        for i, (lm, dm) in enumerate(zip(self.loop_at_a_time, self.loop_at_a_time_disk)):
            lines.append(f"channel {i} (others closed): GM {lm.gain_margin:.4g}, "
                         f"PM {lm.phase_margin_deg:.4g} deg, DM {lm.delay_margin_s:.4g} s, "
                         f"disk {dm.alpha:.4g}")
        d = self.disk
        lines.append(f"multiloop disk margin {d.alpha:.4g} (gain {d.gain_margin[0]:.4g} to "
                     f"{d.gain_margin[1]:.4g}, phase {d.phase_margin_deg:.4g} deg) at "
                     f"{d.frequency:.4g} rad/s" + ("" if d.exact else " (lower bound)"))
        if self.common is not None and self.common.phase_margin_deg is not None:
            lines.append(f"every channel rotated together: PM {self.common.phase_margin_deg:.4g}"
                         " deg" + ("" if self.common.certified else " (NOT certified)"))
        from .mimo_common import NOT_SIMULTANEOUS
        lines.append(NOT_SIMULTANEOUS)
        return "\n".join(lines)


def mimo_margins(L, *, n_freq=2048):
    """Loop-at-a-time and multiloop disk margins of a square loop.

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction or tuple
        Square, strictly proper, discrete-time loop (unit negative feedback).
    n_freq : int, optional
        Grid of the disk margins (:func:`disk_margin`).

    Returns
    -------
    MimoMargins
    """
    from .loops import loop_margins

    A, B, C, D, dt = _as_mimo(L)
    rho = float(_rho_fn(A, B @ C)(1.0)[0])
    stable = rho < 1.0
    disk = disk_margin((A, B, C, D, dt), n_freq=n_freq)
    if not stable:
        return MimoMargins(False, rho, (), (), disk, None, None, None, dt,
                           note="UNSTABLE: no margins")
    lat = tuple(loop_margins(Li) for Li in loop_at_a_time((A, B, C, D, dt)))
    latd = tuple(disk_margin((Li.A, Li.B, Li.C, Li.D, dt), n_freq=n_freq)
                 for Li in loop_at_a_time((A, B, C, D, dt)))

    def smallest(key):
        vals = [getattr(x, key) for x in lat]
        return None if any(v is None for v in vals) else min(vals)
    from .mimo_common import NOT_SIMULTANEOUS, common_phase_margin

    common = common_phase_margin((A, B, C, D, dt))
    note = ("loop at a time: each channel broken with the others closed (a channel "
            "unstable on its own has no SISO margins); " + NOT_SIMULTANEOUS
            + "; multiloop disk margin: "
            + ("mu by D-scaling, exact for m <= 3" if disk.exact
               else "D-scaled upper bound of mu (a lower bound of the margin)"))
    return MimoMargins(True, rho, lat, latd, disk, smallest("gain_margin"),
                       smallest("phase_margin_deg"), smallest("delay_margin_s"), dt, note,
                       common=common)



def fixture_mimo_margins(fixture, user="perfect", *, k_d, n_freq=2048, **keywords):
    """:func:`mimo_margins` of a fixture's ``m x m`` loop at ``k_d``.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    k_d : float
        Design gain in ``[0, 1)``.
    n_freq : int, optional
    **keywords
        The plant keywords of :func:`symbolic.fixture_mimo.fixture_mimo_arrays`.

    Returns
    -------
    MimoMargins
        ``design`` names the fixture and the keywords.
    """
    import control

    from symbolic.fixture_mimo import fixture_mimo_arrays

    if "kind" in keywords:
        raise ValueError("kind= is not a keyword of fixture_mimo_margins (the loop is used)")
    pa = fixture_mimo_arrays(fixture, user, kind="loop", k_d=k_d, **keywords)
    if pa.shape != ():
        raise ValueError(f"fixture_mimo_margins needs scalar parameters (got shape {pa.shape})")
    out = mimo_margins(control.ss(pa.A, pa.B, pa.C, pa.D, pa.dt), n_freq=n_freq)
    return dataclasses.replace(out, design=dict(fixture=repr(fixture), user=user, k_d=k_d,
                                                **keywords))
