"""Private numerical helpers shared by the stability, margin and root-locus
modules.

Everything here works on plain (batched) numpy arrays: the closed-loop matrix
of a discrete loop that is affine and of rank one in a scalar gain,

.. math::

    A(\\gamma) = A_0 + \\gamma\\, u v', \\qquad
    \\det(zI - A(\\gamma)) = \\det(zI - A_0)\\,(1 - \\gamma\\, Q(z)), \\qquad
    Q(z) = v'(zI - A_0)^{-1} u,

so a closed-loop root lies on the unit circle at ``z = e^{j w}`` for a real
gain iff ``Im Q(e^{jw}) = 0``, and then ``gamma = 1 / Q(e^{jw})``
(D-decomposition).  The frequencies are the unit-circle roots of
``Q(z) - Q(1/z)``, computed as the eigenvalues of a linear pencil of size
``2n + 1`` (no characteristic polynomial is ever formed): by QZ for one
system, shift-inverted to a standard eigenvalue problem for a batch (numpy
batches it; systems whose shift-inverted spectrum fails an accuracy check
are redone by QZ), and polished by Newton's method on ``Im Q(e^{jw})``.  ``w = 0`` and ``w = pi`` are always
roots (``Q`` is real there for a real system) and are added explicitly.

Nothing here knows about tasks or users; the public modules wire these
helpers to :mod:`symbolic`.
"""

from __future__ import annotations

import numpy as np

__all__: list[str] = []

#: Relative tolerance of the numerical affine / rank-one checks.
_STRUCTURE_RTOL = 1e-8

#: Candidate pencil eigenvalues with ``| |z| - 1 |`` below this are polished.
_RADIUS_TOL = 1e-5

#: Real shift of the shift-invert transform of the crossing pencil.  Any real
#: number that is not a root of the pencil works; this one is off the unit
#: circle and away from the usual eigenvalues of delay chains (0) and
#: integrators (1).
_SHIFT = -0.6180339887498949


# --------------------------------------------------------------------------
# gains
# --------------------------------------------------------------------------
def _g_from_kd(k_d):
    """Fixture loop-gain factor ``g = k_d / (1 - k_d)`` (inf at ``k_d = 1``)."""
    k_d = np.asarray(k_d, dtype=float)
    with np.errstate(divide="ignore"):
        return k_d / (1.0 - k_d)


def _kd_from_g(g):
    """Inverse of :func:`_g_from_kd`: ``k_d = g / (1 + g)`` (1 at inf)."""
    g = np.asarray(g, dtype=float)
    with np.errstate(invalid="ignore"):
        out = g / (1.0 + g)
    return np.where(np.isinf(g) & (g > 0), 1.0, out)


# --------------------------------------------------------------------------
# eigenvalues
# --------------------------------------------------------------------------
def _spectral_radius(A):
    """Spectral radius of a batch of square matrices ``(..., n, n)``."""
    A = np.asarray(A)
    if A.shape[-1] == 0:
        return np.zeros(A.shape[:-2])
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


# --------------------------------------------------------------------------
# structure
# --------------------------------------------------------------------------
def _affine_rank_one(A_samples, p_samples):
    """Split sampled matrices into ``A0 + (p - p0) u v'``.

    Parameters
    ----------
    A_samples : ndarray, shape (..., k, n, n)
        ``A(p_i)`` at ``k >= 3`` parameter values (the first is the
        reference ``p0``).
    p_samples : ndarray, shape (k,)
        The parameter values, distinct.

    Returns
    -------
    A0 : ndarray (..., n, n)
    u, v : ndarray (..., n)
        Scaled so that ``|u| = |v|``.  Zero where ``A`` does not depend on p.
    affine_err, rank_err : ndarray (...)
        Largest relative misfit of the affine model at the extra samples,
        and ``s2 / s1`` of the slope matrix (0 for an exact rank one).
    """
    A_samples = np.asarray(A_samples, dtype=float)
    p = np.asarray(p_samples, dtype=float)
    A0 = A_samples[..., 0, :, :]
    M = (A_samples[..., 1, :, :] - A0) / (p[1] - p[0])
    scale = np.max(np.abs(A_samples), axis=(-3, -2, -1)) + 1e-300
    pred = A0[..., None, :, :] + (p[2:] - p[0])[:, None, None] * M[..., None, :, :]
    affine_err = np.max(np.abs(pred - A_samples[..., 2:, :, :]), axis=(-3, -2, -1))
    affine_err = affine_err / scale
    U, s, Vt = np.linalg.svd(M)
    s1 = s[..., 0]
    s2 = s[..., 1] if s.shape[-1] > 1 else np.zeros_like(s1)
    with np.errstate(divide="ignore", invalid="ignore"):
        rank_err = np.where(s1 > 0, s2 / np.where(s1 > 0, s1, 1.0), 0.0)
    root = np.sqrt(s1)[..., None]
    u = U[..., :, 0] * root
    v = Vt[..., 0, :] * root
    return A0, u, v, affine_err, rank_err


# --------------------------------------------------------------------------
# frequency response of Q
# --------------------------------------------------------------------------
def _q_response(A0, u, v, z, *, derivative=False):
    """``Q(z) = v'(zI - A0)^{-1} u`` (and ``dQ/dz``), batched over leading axes.

    ``A0`` (K, n, n), ``u``, ``v`` (K, n), ``z`` (K,) complex.  Raises
    :class:`numpy.linalg.LinAlgError` if some ``zI - A0`` is exactly singular.
    """
    n = A0.shape[-1]
    X = z[:, None, None] * np.eye(n) - A0
    x = np.linalg.solve(X, u[..., None].astype(complex))
    q = np.einsum("ki,ki->k", v, x[..., 0])
    if not derivative:
        return q
    y = np.linalg.solve(X, x)
    dq = -np.einsum("ki,ki->k", v, y[..., 0])
    return q, dq


def _gamma_on_circle(A0, u, v, z):
    """Crossing gain ``gamma = 1/Q(z)`` computed as a ratio of determinants.

    ``det(zI - A0 - gamma u v') = 0`` gives ``gamma = -det(X) / det(X_b)``
    with ``X = zI - A0`` and the bordered ``X_b = [[X, u], [v', 0]]``.  This
    is exact (gamma = 0) at an open-loop pole on the circle, where ``Q`` is
    infinite, and gives ``inf`` where ``Q(z) = 0``.
    """
    K, n = u.shape
    X = z[:, None, None] * np.eye(n) - A0
    Xb = np.zeros((K, n + 1, n + 1), dtype=complex)
    Xb[:, :n, :n] = X
    Xb[:, :n, n] = u
    Xb[:, n, :n] = v
    sa, la = np.linalg.slogdet(X)
    sb, lb = np.linalg.slogdet(Xb)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = -(sa / np.where(sb == 0, 1.0, sb)) * np.exp(la - lb)
    gamma = np.where(sb == 0, np.inf, np.where(sa == 0, 0.0, ratio))
    return gamma


# --------------------------------------------------------------------------
# unit-circle crossings (D-decomposition)
# --------------------------------------------------------------------------
def _shift_invert_eigvals(Ms, E, shift):
    """Finite eigenvalues ``z`` of ``(M + z E) w = 0`` from ``Ms = M + shift E``.

    ``mu = eig(Ms^{-1} E)`` and ``z = shift - 1/mu``; ``mu = 0`` (an
    infinite eigenvalue) gives ``nan``.  Batched over the leading axis.
    """
    K = np.linalg.solve(Ms, E)
    mu = np.linalg.eigvals(K)
    big = np.max(np.abs(mu), axis=-1, keepdims=True)
    finite = np.abs(mu) > 1e-13 * np.maximum(big, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(finite, shift - 1.0 / np.where(finite, mu, 1.0), np.nan)


def _qz_eigvals(M, E):
    """Finite eigenvalues of ``(M + z E) w = 0`` by QZ, one system at a time."""
    from scipy.linalg import eigvals

    out = np.empty(M.shape[:2], dtype=complex)
    for i in range(M.shape[0]):
        with np.errstate(all="ignore"):
            z = eigvals(M[i], -E[i])
        out[i] = np.where(np.isfinite(z), z, np.nan)
    return out


def _crossing_pencil(A0, u, v):
    """``(M, E)`` of the crossing pencil, batched (see below)."""
    B, n = u.shape
    m = 2 * n + 1
    eye = np.eye(n)
    M = np.zeros((B, m, m))
    M[:, :n, :n] = -A0
    M[:, :n, 2 * n] = -u
    M[:, n:2 * n, n:2 * n] = eye
    M[:, 2 * n, :n] = v
    M[:, 2 * n, n:2 * n] = -v
    E = np.zeros((B, m, m))
    E[:, :n, :n] = eye
    E[:, n:2 * n, n:2 * n] = -A0
    E[:, n:2 * n, 2 * n] = -u
    return M, E


def _crossing_pencil_eigvals(A0, u, v, shift=_SHIFT, *, method="auto"):
    """Finite eigenvalues ``z`` of the pencil whose determinant is
    ``det(zI - A0) det(I - z A0) (Q(z) - Q(1/z))``.

    Unknowns ``(x1, x2, r)``: ``(zI - A0) x1 = u r``, ``(I - z A0) x2 =
    z u r``, ``v'x1 = v'x2`` (so ``v'x1 = Q(z) r`` and ``v'x2 = Q(1/z) r``),
    written ``(M + z E) w = 0``.  Batched: ``A0`` (B, n, n) -> ``z``
    (B, 2n+1), ``nan`` for infinite eigenvalues.

    ``method="qz"`` solves each pencil by QZ (:func:`scipy.linalg.eigvals`);
    ``"shift"`` shift-inverts all of them in one batched numpy call.
    ``"auto"``: QZ for a single system, else shift-invert, with QZ redoing
    every system whose spectrum misses ``z = 1`` or ``z = -1`` (always
    roots of ``Q(z) - Q(1/z)`` for a real system) by more than 1e-6: the
    accuracy check of the shift-invert transform.
    """
    M, E = _crossing_pencil(A0, u, v)
    if method == "qz" or (method == "auto" and M.shape[0] == 1):
        return _qz_eigvals(M, E)
    try:
        z = _shift_invert_eigvals(M + shift * E, E, shift)
    except np.linalg.LinAlgError:  # the shift hit a root
        return _qz_eigvals(M, E)
    if method == "auto":
        zz = np.where(np.isfinite(z), z, np.inf)
        miss = ((np.min(np.abs(zz - 1.0), axis=-1) > 1e-6)
                | (np.min(np.abs(zz + 1.0), axis=-1) > 1e-6))
        if np.any(miss):
            z[miss] = _qz_eigvals(M[miss], E[miss])
    return z


def _magnitude_pencil_eigvals(A0, u, v, g, shift=_SHIFT):
    """Finite eigenvalues ``z`` where ``g^2 Q(z) Q(1/z) = 1`` (batched).

    Unknowns ``(x1, x2, r)``: ``(I - z A0) x2 = z u r`` (``v'x2 = Q(1/z)
    r``), ``(zI - A0) x1 = u v'x2`` (``v'x1 = Q(z) Q(1/z) r``) and ``v'x1 =
    r / g^2``.  On the unit circle ``Q(1/z) = conj(Q(z))``, so these are the
    gain crossovers ``|g Q(e^{jw})| = 1``.
    """
    B, n = u.shape
    m = 2 * n + 1
    eye = np.eye(n)
    uv = u[:, :, None] * v[:, None, :]
    Ms = np.zeros((B, m, m))
    Ms[:, :n, :n] = shift * eye - A0
    Ms[:, :n, n:2 * n] = -uv
    Ms[:, n:2 * n, n:2 * n] = eye - shift * A0
    Ms[:, n:2 * n, 2 * n] = -shift * u
    Ms[:, 2 * n, :n] = v
    with np.errstate(divide="ignore", over="ignore"):  # g ~ 1e-300: -inf, no crossover
        Ms[:, 2 * n, 2 * n] = -1.0 / np.asarray(g, dtype=float) ** 2
    E = np.zeros((B, m, m))
    E[:, :n, :n] = eye
    E[:, n:2 * n, n:2 * n] = -A0
    E[:, n:2 * n, 2 * n] = -u
    try:
        return _shift_invert_eigvals(Ms, E, shift)
    except np.linalg.LinAlgError:
        return _magnitude_pencil_eigvals(A0, u, v, g, shift=shift * 1.37 + 0.11)


def _q_on_circle(A0, u, v, w):
    """``Q(e^{jw})`` and ``dQ/dw`` for frequencies ``w`` (rad/sample), robust
    to an exactly singular ``zI - A0`` (nan there)."""
    z = np.exp(1j * w)
    try:
        q, dq = _q_response(A0, u, v, z, derivative=True)
    except np.linalg.LinAlgError:
        q = np.empty(w.shape, complex)
        dq = np.empty(w.shape, complex)
        for i in range(w.size):
            try:
                q[i:i + 1], dq[i:i + 1] = _q_response(
                    A0[i:i + 1], u[i:i + 1], v[i:i + 1], z[i:i + 1], derivative=True)
            except np.linalg.LinAlgError:
                q[i], dq[i] = np.nan, np.nan
    return q, dq * 1j * z


def _gain_crossovers(A0, u, v, g):
    """Frequencies ``w`` in [0, pi] where ``|g Q(e^{jw})| = 1`` (one system).

    ``A0`` (n, n), ``u``, ``v`` (n,), ``g > 0``.  Pencil eigenvalues near
    the unit circle, polished by Newton's method on ``|g Q|^2 - 1``.
    """
    A0, u, v = A0[None], u[None], v[None]
    z = _magnitude_pencil_eigvals(A0, u, v, g)[0]
    near = np.isfinite(z) & (np.abs(np.abs(z) - 1.0) < _RADIUS_TOL) & (z.imag >= -1e-12)
    w = np.clip(np.angle(z[near]), 0.0, np.pi)
    w = np.concatenate([w, [0.0, np.pi]])
    K = w.size
    A0k, uk, vk = (np.broadcast_to(x, (K,) + x.shape[1:]) for x in (A0, u, v))
    for _ in range(12):
        q, dq = _q_on_circle(A0k, uk, vk, w)
        h = g * g * np.abs(q) ** 2 - 1.0
        hp = 2.0 * g * g * np.real(np.conj(q) * dq)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(hp != 0, h / np.where(hp != 0, hp, 1.0), 0.0)
        step = np.clip(np.where(np.isfinite(step), step, 0.0), -0.05, 0.05)
        w = np.clip(w - step, 0.0, np.pi)
    q, _ = _q_on_circle(A0k, uk, vk, w)
    ok = np.isfinite(q) & (np.abs(g * np.abs(q) - 1.0) < 1e-9)
    w = np.sort(w[ok])
    if w.size:
        w = w[np.concatenate([[True], np.diff(w) > 1e-9])]
    return w


def _polish_frequencies(A0, u, v, w, *, iters=8):
    """Newton's method on ``Im Q(e^{jw}) = 0`` for interior ``w`` in (0, pi).

    Returns the polished ``w`` and a boolean ``ok`` (in range, relative
    residual ``|Im Q| / |Q|`` below 1e-9).
    """
    w = np.array(w, dtype=float)
    if w.size == 0:
        return w, np.ones(0, dtype=bool)
    for _ in range(iters):
        q, dq = _q_on_circle(A0, u, v, w)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(dq.imag != 0, q.imag / np.where(dq.imag != 0, dq.imag, 1.0), 0.0)
        step = np.clip(np.where(np.isfinite(step), step, 0.0), -0.05, 0.05)
        w = w - step
        if np.all(np.abs(step) <= 1e-15 * np.maximum(1.0, np.abs(w))):
            break
    q, _ = _q_on_circle(A0, u, v, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.abs(q.imag) / np.abs(q)
    ok = (w > 0) & (w < np.pi) & np.isfinite(rel) & (rel < 1e-9)
    return w, ok


def _circle_crossings(A0, u, v):
    """Every real gain at which ``A0 + gamma u v'`` has a unit-circle root.

    Parameters
    ----------
    A0 : ndarray (B, n, n)
    u, v : ndarray (B, n)

    Returns
    -------
    index : ndarray of int (K,)
        Batch index of each crossing.
    w : ndarray (K,)
        Normalised frequency ``w = angle(z)`` in ``[0, pi]`` (rad/sample).
    gamma : ndarray (K,)
        Real crossing gain (``0`` at an open-loop pole on the circle, ``inf``
        where ``Q(e^{jw}) = 0``).
    """
    A0 = np.asarray(A0, dtype=float)
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    B, n = u.shape
    z = _crossing_pencil_eigvals(A0, u, v)
    near = np.isfinite(z) & (np.abs(np.abs(z) - 1.0) < _RADIUS_TOL) & (z.imag >= 0)
    bi, ci = np.nonzero(near)
    w_cand = np.angle(z[bi, ci])
    interior = (w_cand > 1e-7) & (w_cand < np.pi - 1e-7)
    bi, w_cand = bi[interior], w_cand[interior]
    w_pol, ok = _polish_frequencies(A0[bi], u[bi], v[bi], w_cand)
    bi, w_pol = bi[ok], w_pol[ok]
    # the always-real points z = 1 and z = -1
    idx = np.concatenate([bi, np.arange(B), np.arange(B)])
    w = np.concatenate([w_pol, np.zeros(B), np.full(B, np.pi)])
    # deduplicate per batch entry
    order = np.lexsort((w, idx))
    idx, w = idx[order], w[order]
    keep = np.ones(idx.size, dtype=bool)
    keep[1:] = ~((idx[1:] == idx[:-1]) & (np.abs(w[1:] - w[:-1]) < 1e-9))
    idx, w = idx[keep], w[keep]
    # snap near-endpoint interior roots out (the endpoints are exact)
    zc = np.exp(1j * w)
    zc = np.where(w == 0, 1.0 + 0j, np.where(w == np.pi, -1.0 + 0j, zc))
    gamma_c = _gamma_on_circle(A0[idx], u[idx], v[idx], zc)
    gamma = np.where(np.isinf(gamma_c), np.inf, gamma_c.real)
    return idx, w, gamma, zc


# --------------------------------------------------------------------------
# interval assembly
# --------------------------------------------------------------------------
def _runs(mask, joins=None):
    """The runs of consecutive True entries of ``mask`` (1-D booleans).

    Parameters
    ----------
    mask : numpy.ndarray of bool
    joins : callable, optional
        ``joins(j)``: entries ``j`` and ``j + 1`` (both True) may be in one
        run; asked only for such pairs, in order (default: always).

    Returns
    -------
    list of (int, int)
        First and last index of each run, in order.
    """
    runs = []
    i = 0
    while i < mask.size:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j + 1 < mask.size and mask[j + 1] and (joins is None or joins(j)):
            j += 1
        runs.append((i, j))
        i = j + 1
    return runs


def _first_few(items, fmt, n=5):
    """``"a, b, c and 2 more"``: the first ``n`` of ``items``, each ``fmt(item)``,
    for a note naming the points a certificate did not prove."""
    shown = ", ".join(fmt(x) for x in items[:n])
    return shown + (f" and {len(items) - n} more" if len(items) > n else "")


def _pieces_from_breaks(breaks, lo, hi, rho_at, *, scale=1.0):
    """Stable pieces of ``(lo, hi)`` given every candidate breakpoint.

    Parameters
    ----------
    breaks : sequence of float
        Candidate boundaries (unit-circle crossings) in the open (lo, hi).
    lo, hi : float
        Range ends (``hi`` may be ``inf``).
    rho_at : callable
        ``rho_at(values) -> spectral radii`` for a 1-d array of values.
    scale : float
        Typical size of the parameter: the test point of an unbounded last
        sub-interval ``(b, inf)`` is ``2 b + scale``.

    Returns
    -------
    list of (lo, hi)
        Maximal open intervals on which every tested point has spectral
        radius < 1.  A breakpoint at which the spectral radius is clearly
        below one (``< 1 - 1e-6``; a spurious candidate) is merged away; one
        where it equals one (a root touching the circle) stays a split.
        Each test point is decided by ``rho < 1`` as computed, with no
        margin: :func:`_pieces_with_proofs` proves them.
    """
    return _pieces_with_proofs(breaks, lo, hi, rho_at, None, scale=scale)[0]


def _pieces_with_proofs(breaks, lo, hi, rho_at, verdict_at, *, scale=1.0):
    """:func:`_pieces_from_breaks` with each test point's verdict proved.

    ``verdict_at(values) -> (rho, proved)`` (arrays; e.g. the gain maps'
    design-point verdict, :func:`analysis.gainmap._design_point`, or a
    matrix certificate, :mod:`analysis.matrix_verdict`) decides the test
    point of every sub-interval between candidate breaks, and of every
    break whose neighbours are both stable (the merge), in place of
    ``rho_at``'s ``rho < 1``; None takes ``rho_at`` as computed.

    Returns
    -------
    pieces : list of (lo, hi)
    unproved : list of (float, float)
        ``(value, rho)`` of every test point whose verdict is not proved
        (a spectral radius within rounding of 1: its side is the one
        computed, not proved); empty when ``verdict_at`` is None.
    """
    b = np.unique(np.asarray([x for x in breaks if lo < x < hi], dtype=float))
    edges = np.concatenate([[lo], b, [hi]])
    left, right = edges[:-1], edges[1:]
    with np.errstate(invalid="ignore"):
        mids = np.where(np.isinf(right), 2.0 * left + scale, 0.5 * (left + right))
    unproved = []
    if verdict_at is None:
        stable = np.asarray(rho_at(mids)) < 1.0
    else:
        rho_m, ok = verdict_at(mids)
        stable = np.asarray(rho_m) < 1.0
        unproved += [(float(x), float(r)) for x, r, p in zip(mids, rho_m, ok) if not p]
    rho_b = np.asarray(rho_at(b)) if b.size else np.zeros(0)
    merge = np.zeros(b.size, dtype=bool)
    for i in range(1, stable.size):
        merge[i - 1] = bool(stable[i - 1] and stable[i] and rho_b[i - 1] < 1.0 - 1e-6)
    if verdict_at is not None and np.any(merge):
        # a spurious break is merged only where its own verdict is proved
        idx = np.nonzero(merge)[0]
        rho_k, ok = verdict_at(b[idx])
        merge[idx] = (np.asarray(rho_k) < 1.0) & np.asarray(ok, dtype=bool)
    pieces = []
    for i, s in enumerate(stable):
        if not s:
            continue
        if pieces and i > 0 and merge[i - 1]:
            pieces[-1] = (pieces[-1][0], float(right[i]))
        else:
            pieces.append((float(left[i]), float(right[i])))
    return pieces, unproved
