r"""Certified stable sets in a parameter that enters non-affinely (private).

:func:`analysis.stability.stable_intervals` uses the exact D-decomposition
when the closed loop is affine and of rank one in the scanned parameter.  On
the RCM cone ``force`` and ``c`` also set the turn per servo tick
``alpha = c F T`` of the rotating error frame, so the loop is not affine in
them; this module handles that case through the closed form of the rotation
factor (``symbolic/DERIVATION.md``, sections 6 and 9):

.. math::

    \kappa(A) = \frac{\sin((A+1)\alpha) - \sin(A\alpha)}{\alpha}
              = \cos\bigl((A + \tfrac12)\alpha\bigr)\,
                \frac{\sin(\alpha/2)}{\alpha/2},
    \qquad
    K_{[A_0, B)}(\alpha) = \sum_{A=A_0}^{B-1} \kappa(A)
                         = \int_{A_0}^{B} \cos(u\alpha)\,du .

The characteristic polynomial is affine in at most two loop gains,

.. math::

    p(z; x) = P_0(z) + \sum_k \theta_k(x) P_k(z), \qquad
    \theta_k(x) = C_k\, x^{e_k} K_k(\gamma x),

with fixed polynomials ``P_k`` and ``e_k`` in {0, 1}: at ``N = 1`` the
fixture's ``T a kappa(d + L)`` on ``z^(m - L)`` and the operator's
``T c c_tau kappa(d)`` on ``K_h z^(m - d_h)`` plus the arm's taps; for the
perfect user with ``N > 1`` the two frame sums ``T a K_1``, ``T a K_2`` of
the lifted polynomial ``z^(q+L+1)(z - 1) + T a (K_1 z + K_2)``.  Here
``x`` is ``force`` (``gamma = c T``) or ``c`` (``gamma = F T``).

Certificate (Rouche's theorem on the unit circle)
-------------------------------------------------
On a cell ``[x_m - r, x_m + r]``, ``|theta_k(x) - theta_k(x_m)| <= r L_k``
with the closed-form Lipschitz bound ``L_k = C_k (e_k (B - A_0) + (x_m +
r)^{e_k} gamma (B^2 - A_0^2)/2)`` (``|K| <= B - A_0``, ``|K'| <= (B^2 -
A_0^2)/2`` from the integral), and for ``e_k = 1`` also ``C_k (B + A_0)``
(the derivative of the trigonometric form below).  If

.. math:: |p(e^{jw}; x_m)| > \sum_k r L_k |P_k(e^{jw})| \quad \forall w,

every polynomial of the cell has the same number of zeros inside the unit
circle as ``p(.; x_m)`` and none on it: the cell is entirely stable or
entirely unstable.  The inequality is checked on a frequency grid (FFT)
with the Lipschitz bound ``sum_j j |c_j|`` of both sides in ``w`` and a
rounding allowance, bisecting the frequency intervals that do not pass.
Cells that do not pass are bisected; those narrower than the tolerance
that still do not pass hold a boundary.  Each run of adjacent certified
cells is classified by the eigenvalues of the plant matrix at one cell's
midpoint (independent of the closed form; the roots of the closed form must
agree, else ``RuntimeError``), and the closed form is checked against
:func:`symbolic.characteristic_coefficients` and against ``det(zI - A)``
before use.

When every ``e_k = 1`` (the perfect user, or ``c`` with the operator),
``theta_k(x) = (C_k/gamma)(sin(B gamma x) - sin(A_0 gamma x))`` and the loop
is exactly periodic in ``x`` with period ``2 pi / gamma``: the stable set on
an unbounded range follows from one period.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = []

#: Initial number of cells of the certified scan.
_CELLS0 = 256

#: Frequency-interval bisections per cell before the cell is split instead.
_W_LEVELS = 60

#: Largest number of frequency intervals refined per cell and level.
_W_MAX = 256

#: Largest number of cells of one scan (bounded work; beyond it the scan
#: gives up and the caller falls back).
_MAX_CELLS = 200_000

#: Cells per FFT call (bounds the memory: cells x frequencies).
_FFT_BUDGET = 1 << 21


class _ScanTooLong(RuntimeError):
    """The certified scan needed more than ``_MAX_CELLS`` cells."""


# --------------------------------------------------------------------------
# closed form
# --------------------------------------------------------------------------
def _kfun(alpha, a0, b):
    """``K(alpha) = sum_{A=a0}^{b-1} kappa(A) = (sin(b alpha) - sin(a0 alpha)) / alpha``."""
    alpha = np.asarray(alpha, dtype=float)
    return (b - a0) * np.cos(0.5 * (b + a0) * alpha) * np.sinc((b - a0) * alpha / (2 * np.pi))


class _Family:
    """``p(z; x) = P0 + sum_k theta_k(x) P_k`` (ascending coefficients)."""

    def __init__(self, P0, terms, period, gamma):
        self.P0 = np.asarray(P0, dtype=float)
        self.terms = terms  # list of (P_k ascending, C, e, gamma, a0, b)
        self.period = period
        self.gamma = gamma  # turn per tick per unit of the parameter (rad)
        self.n = self.P0.size - 1

    def theta(self, x):
        x = np.asarray(x, dtype=float)
        return [C * x ** e * _kfun(g * x, a0, b) for _, C, e, g, a0, b in self.terms]

    def lipschitz(self, x_hi):
        """Bound of ``|theta_k'|`` on ``[0, x_hi]`` (arrays)."""
        x_hi = np.asarray(x_hi, dtype=float)
        out = []
        for _, C, e, g, a0, b in self.terms:
            bound = abs(C) * (e * (b - a0) + x_hi ** e * g * 0.5 * (b * b - a0 * a0))
            if e == 1:  # theta = (C/g)(sin(b g x) - sin(a0 g x)): |theta'| <= C (b + a0)
                bound = np.minimum(bound, abs(C) * (b + a0))
            out.append(bound)
        return out

    def dtheta(self, x):
        """Exact ``theta_k'(x)``."""
        x = np.asarray(x, dtype=float)
        out = []
        for _, C, e, g, a0, b in self.terms:
            if e == 1:   # theta = (C/g)(sin(b g x) - sin(a0 g x))
                out.append(C * (b * np.cos(b * g * x) - a0 * np.cos(a0 * g * x)))
            else:        # theta = C K(g x), K'(alpha) = -int_a0^b u sin(u alpha) du
                t, wq = np.polynomial.legendre.leggauss(32)
                u = 0.5 * (b - a0) * t + 0.5 * (b + a0)
                kp = -0.5 * (b - a0) * np.sum(wq * u * np.sin(np.multiply.outer(g * x, u)),
                                              axis=-1)
                out.append(C * g * kp)
        return out

    def d2bound(self):
        """Bounds of ``|theta_k''|`` on ``x >= 0``."""
        out = []
        for _, C, e, g, a0, b in self.terms:
            if e == 1:
                out.append(abs(C) * g * (b * b + a0 * a0))
            else:        # |K''| <= int u^2 = (b^3 - a0^3) / 3
                out.append(abs(C) * g * g * (b ** 3 - a0 ** 3) / 3.0)
        return out

    def rounding(self, x):
        """Bound of ``|p_computed(z; x) - p(z; x)|`` on the unit circle from
        the rounding of ``theta_k`` (audit6): ``K``'s cosine argument ``(b +
        a0) alpha / 2`` is rounded by about ``eps (b + a0) |alpha| / 2``, an
        absolute error that no relative allowance covers where the cosine is
        near zero (a large turn); with ``sinc``'s and the products'
        roundings, ``|dK| <= (b - a0) eps (2 (b + a0) |alpha| + 8)`` and
        ``|d theta| <= |C x^e| |dK| + 8 eps |theta|``, times ``sum |P_k|``."""
        x = np.asarray(x, dtype=float)
        eps = np.finfo(float).eps
        out = np.zeros(x.shape)
        for (Pk, C, e, g, a0, b), th in zip(self.terms, self.theta(x)):
            dK = (b - a0) * eps * (2.0 * (b + a0) * np.abs(g * x) + 8.0)
            out += (np.abs(C * x ** e) * dK + 8.0 * eps * np.abs(th)) * np.sum(np.abs(Pk))
        return out

    def coefficients(self, x):
        """Ascending coefficients at ``x`` (K, n + 1)."""
        out = np.broadcast_to(self.P0, (np.size(x), self.n + 1)).copy()
        for (Pk, *_), th in zip(self.terms, self.theta(np.atleast_1d(x))):
            out += th[:, None] * Pk[None, :]
        return out


def _fixture_gains(task, user, design, param, T, st):
    """For a fixture with a moving error frame of the cone's form: ``(gamma,
    Ca, ea, Ch, eh)`` of :func:`_closed_form`, or None.

    The fixture's turn per tick is ``alpha = c F T sigma_rate`` (a circle's
    ``c F T / R``; the cone fixture's ``c F T``).  Used only when every
    piece is checked: ``beta_e = 0``; ``beta_m`` and ``beta_h`` of the
    fixture's derivation linear (``beta_m``) and constant or linear
    (``beta_h``) in ``param`` at 1 and 2 times the design value; and the
    fixture's per-tick factors (24-node quadrature,
    :func:`symbolic.fixture_derive.fixture_rotation_factor`) equal to
    ``kappa(A) = (sin((A+1) alpha) - sin(A alpha)) / alpha`` to 1e-10 at
    every age the loop uses (the closed form is then checked once more
    against the characteristic polynomial and ``det(zI - A)`` by
    :func:`_check_family`).
    """
    from models.fixtures.registry import as_task
    from symbolic.fixture_plants import fixture_derivation

    fx = as_task(task)
    if isinstance(fx, str) or fx.m != 1 or fx.sigma_rate is None:
        return None
    try:
        der = fixture_derivation(fx, user)
    except ValueError:
        return None
    if der.rotation is None or not der.beta_e_zero:
        return None
    from models.params import paper_design

    sr = float(fx.sigma_rate)
    # a reference value of the scanned parameter (it is not in the design)
    x0 = float(design.get(param, paper_design(fx, user)[param]))
    if not (math.isfinite(sr) and sr > 0 and x0 > 0):
        return None
    other = float(design["c"] if param == "force" else design["force"])
    gamma = other * T * sr

    def args(x):
        kw = {k: float(design.get(k, x0 if k == param else 0.0))
              for k in ("c", "c_tau", "k_d", "force", "error_scale", "human_gain")}
        kw[param] = x
        return tuple(kw[k] for k in ("c", "c_tau", "k_d", "force", "error_scale",
                                     "human_gain"))
    s = float(design["error_scale"])
    (_, bm1, bh1), (_, bm2, bh2) = ([float(np.asarray(v)) for v in der.coefficients(*args(x))]
                                    for x in (x0, 2.0 * x0))
    if not (bm1 != 0.0 and abs(bm2 - 2.0 * bm1) <= 1e-12 * abs(bm1)):
        return None
    Ca, ea = -T * s * bm1 / x0, 1
    if user == "human" and bh1 != 0.0:
        if abs(bh2 - bh1) <= 1e-12 * abs(bh1):
            Ch, eh = T * bh1, 0
        elif abs(bh2 - 2.0 * bh1) <= 1e-12 * abs(bh1):
            Ch, eh = T * bh1 / x0, 1
        else:
            return None
    else:
        Ch, eh = 0.0, 0
    alpha = gamma * x0
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames
    ages = np.arange(0, d + L * N + N + 1, dtype=float)
    mine = _kfun(alpha, ages, ages + 1.0)
    got = np.asarray(der.rotation(*args(x0), T, ages), dtype=float)
    if not np.all(np.abs(got - mine) <= 1e-10 * np.maximum(1.0, np.abs(mine))):
        return None
    if user == "human" and Ch != 0.0:
        if der.rotation_h is None:
            return None
        gh = float(np.asarray(der.rotation_h(*args(x0), T, float(d))))
        if abs(gh - float(_kfun(alpha, d, d + 1))) > 1e-10:
            return None
    return gamma, Ca, ea, Ch, eh


def _closed_form(task, user, design, param):
    """The :class:`_Family` of ``param`` or None when there is none.

    The cone with ``param`` in ``force``, ``c``, at ``N = 1`` (any
    user) or for the perfect user (any ``N``); and a fixture whose error
    frame turns in the cone's form (a circle, a sphere, the cone fixture:
    :func:`_fixture_gains`), under the same conditions.
    """
    from models.fixtures.registry import task_family
    from symbolic.plants import _arm_terms
    from symbolic.timing import structure_of

    fixture = not (isinstance(task, str) and task in ("rcm", "path"))
    if (task != "rcm" and not fixture) or param not in ("force", "c"):
        return None
    if design.get("force_filter_hz") is not None or \
            design.get("velocity_bandwidth_hz") is not None or \
            np.any(np.asarray(design.get("virtual_mass") or 0.0) != 0):
        return None  # the controller's own dynamics: no closed form here
    T = float(design["servo_period"])
    arm = _arm_terms(task_family(task), user, design.get("arm_mass", 0.0),
                     design.get("arm_damping", 0.0), design.get("arm_stiffness", 0.0),
                     design.get("lever_arm", 0.1), T)
    st = structure_of(servo_period=T, servo_delay=design["servo_delay"],
                      sensor_period=design.get("sensor_period"),
                      sensor_latency=design["sensor_latency"],
                      human_delay=design.get("human_delay", 0.0), arm=arm is not None)
    d, N, L, dh = (st.servo_delay_ticks, st.sensor_ticks, st.latency_frames,
                   st.human_delay_ticks)
    if N > 1 and user != "perfect":
        return None
    c_tau, s = float(design["c_tau"]), float(design["error_scale"])
    kd = float(design["k_d"])
    g = kd / (1.0 - kd)
    if fixture:
        got = _fixture_gains(task, user, design, param, T, st)
        if got is None:
            return None
        gamma, Ca, ea, Ch, eh = got
    elif param == "force":
        other = float(design["c"])          # a = [c (1 - c_tau) s g] F
        gamma = other * T
        ea, Ca = 1, T * other * (1.0 - c_tau) * s * g
        eh, Ch = 0, T * other * c_tau       # T beta_h = T c c_tau
    else:
        other = float(design["force"])      # a = [(1 - c_tau) F s g] c
        gamma = other * T
        ea, Ca = 1, T * (1.0 - c_tau) * other * s * g
        eh, Ch = 1, T * c_tau
    terms = []
    if N == 1:
        m = st.error_line
        n = d + m + 1
        P0 = np.zeros(n + 1)
        P0[n], P0[n - 1] = 1.0, -1.0
        if Ca != 0.0:
            Px = np.zeros(n + 1)
            Px[m - L] = 1.0
            terms.append((Px, Ca, ea, gamma, d + L, d + L + 1))
        if user == "human":
            Ph = np.zeros(n + 1)
            Ph[m - dh] += float(design["human_gain"])
            if arm is not None:
                for j, ci in enumerate(arm):
                    Ph[m - j] += ci
            if Ch != 0.0 and np.any(Ph):
                terms.append((Ph, Ch, eh, gamma, d, d + 1))
    else:
        q, rho = divmod(d, N)
        a0 = d + L * N
        if rho:
            n = q + L + 2          # z^(q+L+1)(z - 1) + U z + V
            P0 = np.zeros(n + 1)
            P0[n], P0[n - 1] = 1.0, -1.0
            Pu = np.zeros(n + 1)
            Pu[1] = 1.0
            Pv = np.zeros(n + 1)
            Pv[0] = 1.0
            if Ca != 0.0:
                terms.append((Pu, Ca, ea, gamma, a0, a0 + N - rho))
                terms.append((Pv, Ca, ea, gamma, a0 + N - rho, a0 + N))
        else:
            n = q + L + 1          # z^(q+L)(z - 1) + U
            P0 = np.zeros(n + 1)
            P0[n], P0[n - 1] = 1.0, -1.0
            Pu = np.zeros(n + 1)
            Pu[0] = 1.0
            if Ca != 0.0:
                terms.append((Pu, Ca, ea, gamma, a0, a0 + N))
    periodic = all(t[2] == 1 for t in terms)
    return _Family(P0, terms, 2 * np.pi / gamma if periodic else None, gamma)


def _check_family(fam, task, user, design, param, xs):
    """Max relative misfit of the closed form against symbolic and ``det``."""
    import symbolic
    from symbolic.plants import characteristic_coefficients

    xs = np.asarray(xs, dtype=float)
    kw = dict(design)
    kw[param] = xs
    ref = characteristic_coefficients(task, user, method="structure", **kw)  # descending
    mine = fam.coefficients(xs)[:, ::-1]                                       # descending
    k = mine.shape[1]
    extra = ref[:, k:]   # the deadbeat zero roots of the lifted form
    err = float(np.max(np.abs(ref[:, :k] - mine)) + (np.max(np.abs(extra)) if extra.size else 0.0))
    scale = float(np.max(np.abs(ref))) + 1.0
    # and det(zI - A) of the plant at a few points of the circle
    pa = symbolic.plant_arrays(task, user, kind="closed", **kw)
    zs = np.exp(1j * np.array([0.3, 1.1, 2.5]))
    worst = 0.0
    n_full = pa.A.shape[-1]
    for z in zs:
        det = np.linalg.det(z * np.eye(n_full) - pa.A)
        val = np.polyval(mine.T, z) * z ** (n_full - (k - 1))
        worst = max(worst, float(np.max(np.abs(det - val) / (np.abs(det) + np.abs(val) + 1e-300))))
    return max(err / scale, worst)


# --------------------------------------------------------------------------
# the certificate
# --------------------------------------------------------------------------
def _abs_on_circle(coef, M):
    """``|p(e^{j pi i / M})|``, ``i = 0..M``, for ascending coefficients (K, n+1)."""
    return np.abs(np.fft.rfft(coef, n=2 * M, axis=-1))


def _horner_abs(coef, w):
    """``|p(e^{jw})|`` for rows of ``coef`` (K, n+1) and ``w`` (K, J)."""
    z = np.exp(1j * w)
    acc = np.zeros(w.shape, dtype=complex)
    for j in range(coef.shape[1] - 1, -1, -1):
        acc = acc * z + coef[:, j, None]
    return np.abs(acc)


def _rouche_ok(fam, mids, radii):
    """True where the Rouche inequality holds on the whole unit circle."""
    coef = fam.coefficients(mids)
    lip0 = float(np.max(np.sum(np.arange(fam.n + 1) * np.abs(coef), axis=1), initial=1.0))
    M = 1 << int(min(15, max(6, math.ceil(math.log2(16 * max(lip0, fam.n + 1))))))
    step = max(1, _FFT_BUDGET // (2 * M))
    if mids.size > step:
        return np.concatenate([_rouche_chunk(fam, mids[i:i + step], radii[i:i + step], M)
                               for i in range(0, mids.size, step)])
    return _rouche_chunk(fam, mids, radii, M)


def _rouche_chunk(fam, mids, radii, M):
    """Rouche test for one chunk of cells.

    The perturbation ``|p(z; x) - p(z; x_m)|`` on a cell is bounded by the
    smaller of the Lipschitz form ``sum_k r L_k |P_k(z)|`` and the Taylor
    form ``r |sum_k theta_k'(x_m) P_k(z)| + (r^2/2) sum_k M_k |P_k(z)|``
    (``M_k >= |theta_k''|``); the Taylor form keeps the cancellation of the
    gains where a root touches the circle (the lifted cone at ``a = pi/2``).
    """
    K = mids.size
    n = fam.n
    coef = fam.coefficients(mids)
    r = radii
    deltas = [r * L for L in fam.lipschitz(mids + radii)]
    d1 = fam.dtheta(mids)
    m2 = fam.d2bound()
    jj = np.arange(n + 1)
    Dco = np.zeros((K, n + 1))
    for (Pk, *_), dk in zip(fam.terms, d1):
        Dco += dk[:, None] * Pk[None, :]
    lip = np.sum(jj * np.abs(coef), axis=1)
    size = np.sum(np.abs(coef), axis=1)
    pert_l = np.zeros((K, M + 1))
    lip_l = np.zeros(K)
    pert_t = r[:, None] * _abs_on_circle(Dco, M)
    lip_t = r * np.sum(jj * np.abs(Dco), axis=1)
    size_p = r * np.sum(np.abs(Dco), axis=1)
    for (Pk, *_), dk, mk in zip(fam.terms, deltas, m2):
        aPk = np.abs(Pk)
        absP = _abs_on_circle(Pk[None, :], M)
        pert_l += dk[:, None] * absP
        lip_l += dk * np.sum(jj * aPk)
        pert_t += (0.5 * r * r * mk)[:, None] * absP
        lip_t += 0.5 * r * r * mk * np.sum(jj * aPk)
        size_p += dk * np.sum(aPk)
    lip = lip + np.maximum(lip_l, lip_t)
    # rounding allowance (FFT, Horner, the quadrature of theta'), and the
    # coefficients' own rounding from theta's inputs (a large turn, audit6)
    eps = 1e-13 * size + 1e-9 * size_p + fam.rounding(mids)

    def pert_at(ci, w):
        pl = np.zeros(ci.size)
        pt = r[ci] * _horner_abs(Dco[ci], w[:, None])[:, 0]
        for (Pk, *_), dk, mk in zip(fam.terms, deltas, m2):
            a = _horner_abs(Pk[None, :], w[None, :])[0]
            pl += dk[ci] * a
            pt += 0.5 * r[ci] ** 2 * mk * a
        return np.minimum(pl, pt)

    psi = _abs_on_circle(coef, M) - np.minimum(pert_l, pert_t) - eps[:, None]
    ok = np.all(psi > 0, axis=1)
    h = np.pi / M
    lb = 0.5 * (psi[:, :-1] + psi[:, 1:]) - 0.5 * lip[:, None] * h
    bad = ok[:, None] & (lb <= 0)
    # refine the frequency intervals that do not pass (both ends positive)
    ci, ii = np.nonzero(bad)
    lo_w = ii * h
    hi_w = lo_w + h
    psi_lo, psi_hi = psi[ci, ii], psi[ci, ii + 1]
    for _ in range(_W_LEVELS):
        if ci.size == 0:
            break
        counts = np.bincount(ci, minlength=K)
        over = counts > _W_MAX
        if np.any(over):
            ok[over] = False
        keep = ok[ci]
        ci, lo_w, hi_w, psi_lo, psi_hi = ci[keep], lo_w[keep], hi_w[keep], psi_lo[keep], psi_hi[keep]
        if ci.size == 0:
            break
        mid = 0.5 * (lo_w + hi_w)
        psi_mid = _horner_abs(coef[ci], mid[:, None])[:, 0] - pert_at(ci, mid) - eps[ci]
        neg = psi_mid <= 0
        ok[ci[neg]] = False
        half = 0.5 * (hi_w - lo_w)
        lb_l = 0.5 * (psi_lo + psi_mid) - 0.5 * lip[ci] * half
        lb_r = 0.5 * (psi_mid + psi_hi) - 0.5 * lip[ci] * half
        nl, nr = (lb_l <= 0) & ~neg, (lb_r <= 0) & ~neg
        ci = np.concatenate([ci[nl], ci[nr]])
        lo_w, hi_w = np.concatenate([lo_w[nl], mid[nr]]), np.concatenate([mid[nl], hi_w[nr]])
        psi_lo = np.concatenate([psi_lo[nl], psi_mid[nr]])
        psi_hi = np.concatenate([psi_mid[nl], psi_hi[nr]])
    if ci.size:
        ok[ci] = False
    return ok


def _certified_scan(fam, lo, hi, rho_at, tol):
    """Certified pieces of ``(lo, hi)`` (finite) for the family ``fam``.

    Returns ``(pieces, width)``: the maximal runs of certified stable
    cells, their ends at the boundary clusters (uncertified cells, each
    narrower than ``tol * max(1, |x|)``) or at ``lo``/``hi``; ``width`` the
    largest boundary cluster relative to ``max(1, |x|)`` (the achieved
    accuracy of the ends).
    """
    edges = np.linspace(lo, hi, _CELLS0 + 1)
    todo = [(edges[:-1], edges[1:])]
    good_lo, good_hi, bnd_lo, bnd_hi = [], [], [], []
    n_cells = 0
    while todo:
        a, b = todo.pop()
        n_cells += a.size
        if n_cells > _MAX_CELLS:
            raise _ScanTooLong(f"the certified scan needed more than {_MAX_CELLS} cells")
        m, r = 0.5 * (a + b), 0.5 * (b - a)
        ok = _rouche_ok(fam, m, r)
        good_lo.append(a[ok])
        good_hi.append(b[ok])
        fa, fb = a[~ok], b[~ok]
        small = (fb - fa) <= tol * np.maximum(1.0, np.abs(fa))
        bnd_lo.append(fa[small])
        bnd_hi.append(fb[small])
        fa, fb = fa[~small], fb[~small]
        if fa.size:
            fm = 0.5 * (fa + fb)
            todo.append((np.concatenate([fa, fm]), np.concatenate([fm, fb])))
    ga, gb = np.concatenate(good_lo), np.concatenate(good_hi)
    order = np.argsort(ga)
    ga, gb = ga[order], gb[order]
    ba, bb = np.concatenate(bnd_lo), np.concatenate(bnd_hi)
    # runs of adjacent certified cells
    if ga.size == 0:
        return [], 0.0, []
    brk = np.nonzero(ga[1:] != gb[:-1])[0] + 1
    starts = np.concatenate([[0], brk])
    stops = np.concatenate([brk, [ga.size]])
    run_lo, run_hi = ga[starts], gb[stops - 1]
    # classify each run at the midpoint of its widest cell (eigenvalues of A)
    widest = np.array([s + int(np.argmax(gb[s:e] - ga[s:e])) for s, e in zip(starts, stops)])
    xm = 0.5 * (ga[widest] + gb[widest])
    rho = np.asarray(rho_at(xm))
    roots_rho = np.array([np.max(np.abs(np.roots(c[::-1]))) if fam.n else 0.0
                          for c in fam.coefficients(xm)])
    if np.any((rho < 1.0) != (roots_rho < 1.0)):
        i = int(np.argmax((rho < 1.0) != (roots_rho < 1.0)))
        raise RuntimeError(
            f"certified scan: the closed-form polynomial and the plant disagree at "
            f"{xm[i]:.17g} (spectral radius {rho[i]:.6g} against root radius "
            f"{roots_rho[i]:.6g})")
    stable = rho < 1.0
    # boundary clusters
    clusters = []
    if ba.size:
        o = np.argsort(ba)
        ba, bb = ba[o], bb[o]
        cb = np.nonzero(ba[1:] != bb[:-1])[0] + 1
        cs = np.concatenate([[0], cb])
        ce = np.concatenate([cb, [ba.size]])
        clusters = [(float(ba[s]), float(bb[e - 1])) for s, e in zip(cs, ce)]
    pieces = []
    for lo_r, hi_r, st in zip(run_lo, run_hi, stable):
        if not st:
            continue
        if pieces and pieces[-1][1] == lo_r:
            pieces[-1] = (pieces[-1][0], float(hi_r))
        else:
            pieces.append((float(lo_r), float(hi_r)))
    # the accuracy of the ends: the clusters next to a piece
    ends = {e for p in pieces for e in p}
    width = max((abs(q - p) / max(1.0, abs(p)) for p, q in clusters
                 if p in ends or q in ends), default=0.0)
    return pieces, width, clusters
