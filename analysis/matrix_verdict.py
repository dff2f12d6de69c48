"""Proved stable/unstable verdicts of stacked real matrices (power and Stein
certificates).

:func:`matrix_verdicts` proves, cell by cell, whether a real matrix ``A``
(a stack ``(m, n, n)``, e.g. the closed-loop matrices a gain map evaluates by
eigenvalues) is Schur stable (``rho(A) < 1``) or not.  Two certificates, the
cheap one first:

* a *power certificate* (Theorem P below): the powers ``A^k``, ``k = 2^j``,
  by repeated squaring with an entrywise bound ``E`` of their error, prove
  ``rho(A) < 1`` where ``rho(|Y| + E) < 1`` (bounded from above by the
  Collatz-Wielandt ratio) and ``rho(A) > 1`` where ``|tr A^k| > n``; about
  three ``n^3`` products a squaring, no eigendecomposition;
* a *Stein certificate* (Theorem S) on the cells the first leaves (an
  eigenvalue within ~1e-4 of the unit circle, a transient growth the error
  bound cannot follow): one symmetric candidate ``P`` per cell from the
  eigendecomposition.

Where both fail (an eigenvalue within rounding of the unit circle, an
ill-conditioned eigenbasis close to it) the cell is *not proved*; the
certificates never guess.  Both cover the same allowance: the stored matrix
and every ``A + dA`` with ``|dA| <= eta |A|`` entrywise (item 2 below).

Theorem P (powers)
------------------
Let ``A`` be real ``n x n``, ``k >= 1``, ``Y`` real and ``E >= 0`` (entrywise)
with ``|A^k - Y| <= E`` entrywise.

(a) If ``rho(|Y| + E) < 1``, then ``rho(A) < 1``.
(b) If ``|tr Y| - sum_i E_ii > n``, then ``rho(A) > 1``.

Proof.  (a) ``|A^k| <= |Y| + E`` entrywise, so by Perron-Frobenius
monotonicity (R. A. Horn and C. R. Johnson, Matrix Analysis, 2nd ed., 2013,
Thm. 8.1.18: ``|B| <= C`` implies ``rho(B) <= rho(|B|) <= rho(C)``)
``rho(A)^k = rho(A^k) <= rho(|Y| + E) < 1``.  (b) ``|tr A^k| >= |tr Y| -
sum_i |(A^k - Y)_ii| > n``, and ``|tr A^k| = |sum_i l_i^k| <= n rho(A)^k``,
so ``rho(A)^k > 1``.  []

For (a), ``rho(N)`` of the non-negative ``N = |Y| + E`` is bounded above by
the Collatz-Wielandt ratio (Horn-Johnson Cor. 8.1.29): ``rho(N) <= max_i
(N w)_i / w_i`` for every ``w > 0``; ``w`` is two power steps of ``N`` a
level (warm-started from the previous level's), floored at ``2^-30``, so the
bound approaches ``rho(N)`` (and is below the infinity norm, ``w = 1``).
(b) sees the dominant eigenvalues once ``rho^k`` exceeds the others' sum; a
complex pair's ``2 r^k cos(k theta)`` can be small at one ``k = 2^j``, not
at every one.

The squarings (``u = 2^-53``, ``gamma_k = k u / (1 - k u)``; ``u32 =
2^-24``, ``gamma32_k`` likewise).  ``X_0 = A``, ``E_0 >= eta |A|``
(item 2: every ``A' = A + dA`` has ``|A' - X_0| <= E_0``).  Given
``|A'^{2^j} - X_j| <= E_j`` (``A'^{2^j} = X_j + D``, ``|D| <= E_j``),
``X_{j+1} = fl(X_j X_j)`` (float64, any order of the inner products, FMA or
not) satisfies

    ``|A'^{2^{j+1}} - X_{j+1}| <= |X_j D + D X_j + D^2| + |fl(X_j X_j) - X_j X_j|
    <= |X_j| E_j + E_j |X_j| + E_j E_j + gamma_n |X_j| |X_j| + n 2^-1074``

(Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., eq. (3.13);
an underflowing product adds at most ``2^-1075``, or ``2^-1022`` where the
hardware flushes to zero).  ``E_{j+1}`` is that bound evaluated in float32
rounding upwards (:func:`_power_step`; round to nearest, with gradual
underflow or flush-to-zero: every float32 operand is kept a normal number,
so an underflowing float32 result loses at most ``2^-126``):
``Xa = up32(|X_j|) >= |X_j|`` (nearest float32, times ``1 + 2^-22``, plus
``2^-125``: each rounding of a normal value loses at most a factor ``1 -
u32``, an underflowing one ``2^-126``), ``G = fl32(fl32(g Xa + E_j) + 2^-120)``
with ``g >= gamma_n`` (the floor ``2^-120`` outweighs the ``2^-126`` an
underflowing ``g Xa`` can lose, so ``G >= (1 - u32)^3 (gamma_n |X_j| + E_j)``
with no absolute term), ``F = fl32(Xa + E_j) >= (1 - u32) (|X_j| + E_j)``,
and ``E_{j+1} = fl32(fl32(fl32(Xa G) + fl32(E_j F)) c) + t``,
``c = fl32(1 + gamma32_{n+10}) >= (1 - u32)^-(n+9)``, ``t = (2n + 8)
2^-125`` (the ``2 (2n - 1) 2^-126`` the two products' multiplications and
additions can lose to underflow, the float64 ``(2n - 1) 2^-1022``, and the
last three operations): every term is non-negative, each product loses at
most a factor ``(1 - u32)^n`` and ``(2n - 1) 2^-126``, so ``E_{j+1}`` is at least the bound (and ``>= t``, a normal
number).  A value above float32's range becomes ``inf`` and the cell is
left unproved.

The tests are evaluated rounding upwards too: the Collatz ratio from
``fl(|Y| w) (1 + gamma_{2n+1}) + (2n + 1) 2^-1022`` and ``fl32(E w) (1 +
gamma32_{n+2}) + n 2^-125`` (upper bounds of ``|Y| w`` and ``E w``), the ratio and the sum
raised by ``1 + gamma_4``; the trace's ``|fl(sum Y_ii)|`` less an upper
bound of ``gamma_n sum |Y_ii| + sum E_ii`` (and ``(2n + 4) 2^-1022`` for
underflow), and ``> n (1 + 4 u)``.  At most
``_POWER_LEVELS`` squarings (``k <= 2^16``); a cell is dropped as soon as a
bound is not finite.  The bound and the tests are invariant under diagonal
similarity, so no balancing is needed.

Theorem S (Stein)
-----------------
Let ``A`` be real ``n x n``, ``P = P^T`` real and ``M = P - A^T P A``
positive definite.

(a) If ``P`` is positive definite, ``rho(A) < 1``.
(b) If ``x^T P x < 0`` for some real ``x``, ``rho(A) > 1``.

This is the use made here of the discrete Lyapunov (Stein) inertia theorem
(Ostrowski-Schneider 1962, discrete case: H. K. Wimmer, "On the
Ostrowski-Schneider inertia theorem", J. Math. Anal. Appl. 41 (1973);
P. Lancaster and M. Tismenetsky, The Theory of Matrices, 2nd ed., 1985,
Sec. 13.2): ``M > 0`` implies that ``A`` has no eigenvalue on the unit
circle and as many outside it as ``P`` has negative eigenvalues.  The two
parts used have a short proof.  For an eigenpair ``A v = l v`` (``v``
complex, ``v != 0``): ``v^H M v = (1 - |l|^2) v^H P v`` and ``v^H M v > 0``,
so ``|l| = 1`` is impossible, and (a) follows since ``v^H P v > 0``.  For
(b): if ``rho(A) < 1``, summing ``y^T P y = y^T M y + (A y)^T P (A y)``
along ``y = A^k x`` gives ``x^T P x = sum_k (A^k x)^T M (A^k x) > 0``
(``A^k -> 0``), a contradiction; with ``|l| = 1`` excluded, ``rho(A) > 1``.
(b) needs only ``M >= 0`` for ``rho(A) >= 1``; ``M > 0`` is tested anyway.

Candidate
---------
``A`` is first balanced, ``A <- D^{-1} A D`` with ``D`` diagonal of powers
of 2 (:func:`_balance`; exact, so the verdict and the entrywise allowance
below are unchanged).  From the eigendecomposition ``A = V L V^{-1}`` (:func:`numpy.linalg.eig`),
``W = V^{-1}`` and ``D = diag(1 / (1 - |l_i|^2))``: ``P = Re(W^H D W)``,
symmetrised.  In exact arithmetic ``W^H D W`` is real (``D`` takes equal
values on conjugate eigenvalues) and ``P - A^T P A = W^H W > 0``.  ``P`` is
only a candidate: every inequality below is tested on the *stored* ``P``.

Rigorous tests (``u = 2^-53``, ``gamma_k = k u / (1 - k u)``)
----------------------------------------------------------------
1. ``M``'s rounding (N. J. Higham, Accuracy and Stability of Numerical
   Algorithms, 2nd ed., 2002, eq. (3.13): ``|fl(X Y) - X Y| <= gamma_n |X||Y|``
   for any order of the inner products).  With ``B = fl(P A)``,
   ``C = fl(A^T B)``, ``M~ = fl(P - C)``:
   ``|M~ - M| <= gamma_1 |M~| + gamma_n |A|^T |B| + gamma_n |A|^T |P| |A| = R``
   entrywise (the bound itself evaluated in floating point and multiplied
   by ``1 + gamma_{2n+4}``: its terms are non-negative, so rounding can only
   lower them by that factor; plus ``3 n (1 + n max|A_ij|) 2^-1022`` per
   entry for underflow: each inner product's underflow error is at most
   ``n 2^-1074``, carried through one more product with ``|A|``).
   ``S``, the lower triangle of ``M~`` mirrored, is symmetric with
   ``||S - M||_2 <= ||max(R, R^T)||_inf =: e_M``.
2. Perturbation allowance.  For every ``A' = A + dA`` with
   ``|dA| <= eta |A|`` entrywise:
   ``|(P - A'^T P A') - M| <= |A|^T |P| |dA| + |dA|^T |P| |A| + |dA|^T |P| |dA|
   <= eta (2 + eta) |A|^T |P| |A|``, added to the last term of ``R`` (so
   ``R``'s coefficient there is ``gamma_n + eta (2 + eta)``).
   ``eta = 1e-11`` (:data:`MATRIX_ETA`) is an allowance for the rounding of
   the matrix's own construction (``symbolic.plant_arrays`` in float64),
   which is *not* bounded rigorously: a verdict is proved for the matrix as
   computed and for every matrix within that relative distance of it,
   entry by entry (structural zeros stay zero).  A normwise allowance
   (``||dA||_2 <= eta ||A||_F``) was tried and proves nothing on the
   force-filter map: there ``||P||_F ~ 4e7`` and ``||A||_F^2 ~ 1e5``.
3. Positive definiteness (S. M. Rump, "Verification of positive
   definiteness", BIT Numer. Math. 46 (2006) 433-452; Higham Thm. 10.3):
   if the floating-point Cholesky factorisation (any order of the inner
   products, correctly rounded sqrt) of ``H~ = fl(H - c I)`` (symmetric
   ``H``) runs to completion, then ``R~^T R~ = H~ + dH`` with
   ``|dH| <= gamma_{n+1} |R~|^T |R~|`` and, since
   ``||r_j||^2 <= H~_jj / (1 - gamma_{n+1})`` (Rump's a-priori bound),
   ``||dH||_2 <= a tr(H~)``, ``a = gamma_{n+1} / (1 - gamma_{n+1})``;
   ``H~ = H - c I + F`` with ``|F_jj| <= gamma_1 |H~_jj|``.  So
   ``H >= (c - gamma_1 max_j H~_jj - a tr(H~)) I =: mu I`` (evaluated rounding
   upwards, less ``2 n (2 n + max_j H~_jj) 2^-1022`` for underflow, above
   the multiples of ``n (2 n + max_j H_jj) 2^-1074`` of Rump's analysis).  ``M`` (every ``M'``) is
   positive definite when ``mu > e_M`` for ``H = S``; ``P`` is when
   ``mu > 0`` for ``H = P``.
4. A negative direction: ``x`` the real or imaginary part of the eigenvector
   of the largest ``|l_i| > 1`` (``x^H P x = d_i < 0`` in exact arithmetic
   for the complex vector, so one of the two parts has ``x^T P x < 0``);
   ``q~ = fl(x^T (P x))`` with ``|q~ - x^T P x| <= gamma_{2n+1} |x|^T |P| |x|``
   (``2 gamma_n + gamma_n^2 <= gamma_{2n+1}``; the bound times
   ``1 + gamma_{2n+2}``, plus underflow); proved where
   ``q~ + bound < 0``.

A cell whose eigenvalues say stable tries (1)-(3) with ``P``; one that says
unstable tries (1), (2), (4).  A Stein verdict is proved only on the side
the eigenvalues give (they agree wherever a proof exists).  A power verdict
is a proof of its side; callers holding other eigenvalues of the same
matrix (:func:`analysis.spectral._stein_proved`: ``numpy.linalg.eigvals``)
count it only where they agree, so their ``stable = rho < 1`` is unchanged
and ``proved`` says which cells are certain.  Cells with non-finite
entries, a singular ``V`` or a failed test are not proved.

Cost: the power certificate about 6 ``n^3`` flops a squaring (one float64
and two float32 products), up to 16 squarings, most cells of the maps
proved in 4-9 (0.3-0.5 of ``numpy.linalg.eigvals``' time on the 47-state
maps); the Stein certificate on the cells left: about 12 ``n^3`` flops of
batched products and one ``numpy.linalg.eig`` and ``inv`` per cell, two
Cholesky factorisations (stacked potrf, else ``n``-step column loops
vectorised over the cells: a failure marks its cell, never the stack).
Chunks of ~4 MB of the Stein's work arrays (at least 64 cells).
"""

from __future__ import annotations

import numpy as np

__all__ = ["matrix_verdicts", "MATRIX_ETA"]

#: Entrywise relative allowance for the matrices' own construction error,
#: covered by every proof (item 2 of the module notes).
MATRIX_ETA = 1e-11

_U = 2.0 ** -53
_TINY = 2.0 ** -1022
#: Work bytes per chunk (about 24 real n x n arrays a cell at once), and at
#: least ``_CHUNK_MIN`` cells a chunk (the per-chunk overhead, ~5 ms at
#: n = 47, stays below ~10 %); at n = 47 a chunk's work arrays are ~27 MB.
_CHUNK_BYTES = 4 * 2 ** 20
_CHUNK_MIN = 64
#: Squarings of the power certificate (``A^k`` up to ``k = 2^16``): cells
#: left after them (an eigenvalue within ~1e-4 of the unit circle) take the
#: Stein certificate.
_POWER_LEVELS = 16
_U32 = 2.0 ** -24
_F22 = np.float32(1.0 + 2.0 ** -22)
_T125 = np.float32(2.0 ** -125)
_FLOOR32 = np.float32(2.0 ** -120)
_W_FLOOR = np.float32(2.0 ** -30)


def _gamma(k):
    return k * _U / (1.0 - k * _U)


def _gamma32(k):
    return k * _U32 / (1.0 - k * _U32)


def _up(x, k):
    """``x`` (non-negative, computed with ``k`` roundings) raised to an upper
    bound of its exact value: times ``1 + gamma_{k+1}``, plus ``k`` tiny."""
    return x * (1.0 + _gamma(k + 1)) + (k + 1) * _TINY


def _up32(x):
    """A float32 array ``>= x`` entrywise (``x`` float64, ``>= 0``): the
    nearest float32 (``>= x (1 - u32)``, or ``>= x - 2^-126`` below float32's
    normal range, flushed or not) times ``1 + 2^-22`` and plus ``2^-125``,
    each rounded to nearest (Theorem P's notes): a normal number."""
    y = x.astype(np.float32)
    y *= _F22
    y += _T125
    return y


def _power_consts(n):
    """Theorem P's float32 constants at size ``n``: ``g >= gamma_n``,
    ``c >= 1 + gamma32_{n+9}``, ``t = (2n + 8) 2^-125``."""
    return (np.float32(_gamma(n + 1) * (1.0 + 2.0 ** -20)),
            np.float32(1.0 + _gamma32(n + 10)), np.float32((2 * n + 8) * 2.0 ** -125))


def _power_step(X, aX, E):
    """One squaring of Theorem P: ``(Y, E')`` with ``Y = fl(X X)`` (float64)
    and ``E'`` (float32) ``>= |X| E + E |X| + E E + gamma_n |X||X| + n
    2^-1074`` entrywise, so ``|A'^{2k} - Y| <= E'`` wherever ``|A'^k - X| <=
    E`` (``aX = |X|``)."""
    g, c, t = _power_consts(X.shape[-1])
    Y = np.matmul(X, X)
    Xa = _up32(aX)
    G = g * Xa
    G += E
    G += _FLOOR32
    S = np.matmul(Xa, G)
    S += np.matmul(E, Xa + E)
    S *= c
    S += t
    return Y, S


def _collatz(aY, E, w32):
    """``(bound, w32')``: ``bound >= max_i (N w)_i / w_i >= rho(N)`` for
    ``N = |Y| + E`` (``aY = |Y|``; Theorem P's notes), after two power steps
    of ``N`` from the positive float32 ``w32`` (m, n, 1); ``w32'`` the next
    start."""
    n = aY.shape[-1]
    cv, tv = 1.0 + _gamma32(n + 2), n * 2.0 ** -125
    for step in range(2):
        w = w32.astype(float)
        v = _up(np.matmul(aY, w)[..., 0], 2 * n) + (
            np.matmul(E, w32)[..., 0].astype(float) * cv + tv)
        if step:
            bound = _up(np.max(v / w[..., 0], axis=1), 3)
        w32 = (v / np.max(v, axis=1, keepdims=True)).astype(np.float32)[..., None]
        w32 += _W_FLOOR
    return bound, w32


def _trace_low(Y, E):
    """A lower bound of ``|tr A'^k|`` for every ``A'`` with ``|A'^k - Y| <=
    E`` (Theorem P (b)): ``|fl(tr Y)|`` less an upper bound of ``gamma_n
    sum |Y_ii| + sum E_ii``."""
    n = Y.shape[-1]
    d = np.einsum("ijj->ij", Y)
    return np.abs(np.sum(d, axis=1)) - _up(
        _gamma(n) * np.sum(np.abs(d), axis=1) + np.einsum("ijj->i", E).astype(float),
        2 * n + 3)


def _power_verdicts(A, eta, levels=_POWER_LEVELS):
    """Theorem P of the module notes on the finite stack ``A`` (m, n, n):
    ``(stable, proved)`` per cell, ``stable`` the proved side (False where
    not proved)."""
    m, n, _ = A.shape
    stable = np.zeros(m, dtype=bool)
    proved = np.zeros(m, dtype=bool)
    if m == 0:
        return stable, proved
    X, aX = A, np.abs(A)
    # E_0 >= eta |A|: fl(eta |A|) is within a factor 1 - u of it, up32 adds
    # more than that (and 2^-125)
    E = _up32(aX * eta)
    w32 = np.ones((m, n, 1), dtype=np.float32)
    act = np.arange(m)
    for _ in range(levels):
        Y, E = _power_step(X, aX, E)
        aY = np.abs(Y)
        bound, w32 = _collatz(aY, E, w32)
        tr = _trace_low(Y, E)
        st = np.isfinite(bound) & (bound < 1.0)
        un = np.isfinite(tr) & (tr > n * (1.0 + 4.0 * _U))
        done = st | un
        stable[act[st]] = True
        proved[act[done]] = True
        keep = ~done & np.isfinite(bound)
        if not keep.all():
            act = act[keep]
            if not act.size:
                break
            Y, aY, E, w32 = Y[keep], aY[keep], E[keep], w32[keep]
        X, aX = Y, aY
    return stable, proved


def _cholesky_ok(H):
    """Floating-point Cholesky of the stack ``H`` (m, n, n) (lower triangle
    read): ``ok`` per cell (every pivot finite and positive).  First
    :func:`numpy.linalg.cholesky` on the stack (LAPACK ``potrf``, blocked:
    the same inner products in another order, which Higham's Thm. 10.3
    allows); where it raises, column by column vectorised over the cells,
    a failed cell continuing on a unit pivot so that the others are
    unaffected."""
    m, n, _ = H.shape
    try:  # LAPACK potrf on the whole stack (raises if any cell fails)
        L = np.linalg.cholesky(H)
        return np.all(np.isfinite(L.reshape(m, -1)), axis=1)
    except np.linalg.LinAlgError:
        pass
    L = np.zeros_like(H)
    ok = np.ones(m, dtype=bool)
    for j in range(n):
        if j:
            lj = L[:, j, :j]
            s = H[:, j, j] - np.einsum("ij,ij->i", lj, lj)
        else:
            s = H[:, j, j].copy()
        good = np.isfinite(s) & (s > 0.0)
        ok &= good
        s = np.where(good, s, 1.0)
        d = np.sqrt(s)
        L[:, j, j] = d
        if j + 1 < n:
            col = H[:, j + 1:, j]
            if j:
                col = col - np.matmul(L[:, j + 1:, :j], L[:, j, :j, None])[..., 0]
            L[:, j + 1:, j] = col / d[:, None]
    ok &= np.all(np.isfinite(L.reshape(m, -1)), axis=1)
    return ok


def _pd_margin(H, c):
    """Rigorous lower bound ``mu`` of the smallest eigenvalue of the
    symmetric stacks ``H`` (m, n, n), where the Cholesky factorisation of
    ``fl(H - c I)`` completes (item 3 of the module notes), else ``-inf``."""
    m, n, _ = H.shape
    Ht = H.copy()
    idx = np.arange(n)
    Ht[:, idx, idx] = H[:, idx, idx] - c[:, None]
    ok = _cholesky_ok(Ht)
    diag = Ht[:, idx, idx]
    a = _gamma(n + 1) / (1.0 - _gamma(n + 1))
    tr = _up(np.sum(np.abs(diag), axis=1), n)
    dmax = np.max(np.abs(diag), axis=1)
    loss = _up(a * tr + _gamma(1) * dmax, 3) + 2 * n * (2 * n + dmax) * _TINY
    # c - loss rounded downwards: subtract a relative ulp more
    mu = (c - loss) - 2 * _U * (np.abs(c) + loss)
    return np.where(ok & np.isfinite(mu), mu, -np.inf)


def _balance(A, sweeps=6):
    """``D^{-1} A D`` with ``D`` diagonal of powers of 2, per cell of the
    stack (balancing in the 1-norm: ``D_ii`` moves the off-diagonal sums of
    row and column ``i`` towards each other, all ``i`` at once, a few
    sweeps): exactly similar to ``A`` (a power-of-2 scaling is exact;
    checked entry by entry, a cell where it is not keeps ``A``).  The
    certificate of the module notes is invariant under it (so is the
    entrywise allowance ``|dA| <= eta |A|``) while ``P`` gets better scaled."""
    m, n, _ = A.shape
    e = np.zeros((m, n))
    B = A.copy()
    idx = np.arange(n)
    for _ in range(sweeps):
        absB = np.abs(B)
        absB[:, idx, idx] = 0.0
        c, r = np.sum(absB, axis=1), np.sum(absB, axis=2)  # column, row sums
        use = (c > 0) & (r > 0) & np.isfinite(c) & np.isfinite(r)
        k = np.round(0.5 * np.log2(np.where(use, r, 1.0) / np.where(use, c, 1.0)))
        k = np.clip(k, -60.0, 60.0)
        if not np.any(k):
            break
        f = 2.0 ** k
        B *= f[:, None, :] / f[:, :, None]  # B_ij 2^(k_j - k_i), exact
        e += k
    return _exact_or_original(A, B, e)


def _exact_or_original(A, B, e):
    """``B`` where it is exactly ``D^{-1} A D`` (``D = diag(2^e)``), else ``A``."""
    m = A.shape[0]
    d = 2.0 ** e
    exact = np.all((B * d[:, :, None] / d[:, None, :] == A).reshape(m, -1), axis=1)
    exact &= np.all(np.isfinite(B.reshape(m, -1)), axis=1)
    B[~exact] = A[~exact]
    return B


def _balance_osborne(A, sweeps=4):
    """As :func:`_balance`, one row and column at a time (Osborne's
    iteration, as LAPACK's ``gebal`` without permutations): slower (``n``
    steps a sweep), balances some cells :func:`_balance` leaves; used on the
    cells the first try does not prove."""
    m, n, _ = A.shape
    e = np.zeros((m, n))
    B = A.copy()
    for _ in range(sweeps):
        for i in range(n):
            col, row = np.abs(B[:, :, i]), np.abs(B[:, i, :])
            col[:, i] = 0.0
            row[:, i] = 0.0
            c, r = np.sum(col, axis=1), np.sum(row, axis=1)
            use = (c > 0) & (r > 0) & np.isfinite(c) & np.isfinite(r)
            k = np.round(0.5 * np.log2(np.where(use, r, 1.0) / np.where(use, c, 1.0)))
            k = np.clip(k, -60.0, 60.0) * ((c * 2.0 ** k + r * 2.0 ** -k) < 0.95 * (c + r))
            if not np.any(k):
                continue
            f = 2.0 ** k
            B[:, :, i] *= f[:, None]
            B[:, i, :] /= f[:, None]
            e[:, i] += k
    return _exact_or_original(A, B, e)


def _candidates(A):
    """``(P, lam, V, ok)``: the candidate ``P`` of the module notes, the
    eigenvalues and eigenvectors; ``ok`` False where ``V`` is singular or
    anything is non-finite."""
    m, n, _ = A.shape
    lam, V = np.linalg.eig(A)
    ok = np.all(np.isfinite(lam), axis=1) & np.all(np.isfinite(V.reshape(m, -1)), axis=1)
    W = np.empty_like(V)
    try:
        W[:] = np.linalg.inv(np.where(ok[:, None, None], V, np.eye(n)))
    except np.linalg.LinAlgError:
        for i in range(m):
            try:
                W[i] = np.linalg.inv(V[i]) if ok[i] else np.eye(n)
            except np.linalg.LinAlgError:
                ok[i] = False
                W[i] = np.eye(n)
    g = 1.0 - np.abs(lam) ** 2
    ok &= np.all(g != 0.0, axis=1)
    d = 1.0 / np.where(g != 0.0, g, 1.0)
    P = np.matmul(np.conj(np.swapaxes(W, 1, 2)), d[:, :, None] * W).real
    P = 0.5 * (P + np.swapaxes(P, 1, 2))  # exactly symmetric
    ok &= np.all(np.isfinite(P.reshape(m, -1)), axis=1)
    return P, lam, V, ok


def _stein_margin(A, P, eta):
    """Rigorous ``(S, e)``: ``S`` symmetric floating point with
    ``||S - (P - A'^T P A')||_2 <= e`` for every ``A'`` with
    ``|A' - A| <= eta |A|`` (items 1 and 2 of the module notes)."""
    m, n, _ = A.shape
    B = np.matmul(P, A)
    At = np.swapaxes(A, 1, 2)
    Mt = P - np.matmul(At, B)
    absA, absAt = np.abs(A), np.abs(At)
    R = (_gamma(1) * np.abs(Mt)
         + _gamma(n) * np.matmul(absAt, np.abs(B))
         + (_gamma(n) + eta * (2.0 + eta)) * np.matmul(absAt,
                                                       np.matmul(np.abs(P), absA)))
    amax = np.max(absA.reshape(m, -1), axis=1)
    R = _up(R, 2 * n + 3) + (3 * n * _TINY * (1.0 + n * amax))[:, None, None]
    Rs = np.maximum(R, np.swapaxes(R, 1, 2))
    e_m = _up(np.max(np.sum(Rs, axis=2), axis=1), n)
    low = np.tril(Mt)
    S = low + np.swapaxes(np.tril(Mt, -1), 1, 2)
    return S, e_m


def _negative_direction(P, lam, V):
    """True per cell where a real ``x`` with ``x^T P x < 0`` is proved
    (item 4 of the module notes): the parts of the eigenvector of the
    largest ``|l|``."""
    m, n, _ = P.shape
    i = np.argmax(np.abs(lam), axis=1)
    v = V[np.arange(m), :, i]
    out = np.zeros(m, dtype=bool)
    for x in (v.real, v.imag):
        q, bound = _quadratic(P, x)
        # fl(q + bound) < 0 implies q + bound < 0 (rounding is monotone)
        out |= np.isfinite(q) & np.isfinite(bound) & (q + bound < 0.0)
    return out


def _quadratic(P, x):
    """``(q, bound)`` per cell: ``q = fl(x^T (P x))`` and an upper bound of
    ``|q - x^T P x|`` (item 4 of the module notes)."""
    n = P.shape[-1]
    x = np.ascontiguousarray(x)
    q = np.einsum("ij,ij->i", x, np.einsum("ijk,ik->ij", P, x))
    ax = np.abs(x)
    bound = _up(_gamma(2 * n + 1) * np.einsum("ij,ij->i", ax,
                                         np.einsum("ijk,ik->ij", np.abs(P), ax)),
                2 * n + 1) + 2 * n * _TINY
    return q, bound


def matrix_verdicts(A, eta=MATRIX_ETA):
    """Proved Schur-stability verdicts of a stack of real matrices.

    Parameters
    ----------
    A : array_like, (..., n, n)
        Real matrices (e.g. closed-loop matrices per model step).
    eta : float, optional
        Relative allowance ``|dA| <= eta |A|`` (entrywise) every proof
        covers (default :data:`MATRIX_ETA`; 0 proves the stored matrices
        only).

    Returns
    -------
    stable : ndarray of bool, (...)
        ``rho(A) < 1``: the proved side where a power certificate holds,
        else by the eigenvalues of :func:`numpy.linalg.eig`.
    proved : ndarray of bool, (...)
        The verdict ``stable`` is proved (see the module notes: a power
        certificate, ``rho(|Y| + E) < 1`` or ``|tr Y| - tr E > n`` for a
        computed ``Y`` and a rigorous entrywise bound ``E >= |A^k - Y|``,
        else a Stein certificate ``P - A^T P A > 0`` with ``P > 0``, or
        with ``x^T P x < 0``; verified in floating point with rounding
        bounds), for ``A`` and every ``A + dA`` with ``|dA| <= eta |A|``.

    Raises
    ------
    ValueError
        If ``A`` is not a stack of real square matrices or ``eta`` is not
        finite and >= 0.

    Examples
    --------
    A rotation by 1 rad scaled by ``r``: eigenvalues ``r e^{+-i}``.

    >>> c, s = np.cos(1.0), np.sin(1.0)
    >>> A = np.array([[[c, -s], [s, c]]]) * np.array([0.999, 1.001, 1 + 1e-13])[:, None, None]
    >>> st, pr = matrix_verdicts(A)
    >>> st.tolist(), pr.tolist()
    ([True, False, False], [True, True, False])
    """
    A = np.asarray(A)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2] or np.iscomplexobj(A) or \
            not np.issubdtype(A.dtype, np.number):
        raise ValueError(f"A: expected a real array of shape (..., n, n), got dtype "
                         f"{A.dtype} and shape {A.shape}")
    if not (isinstance(eta, (int, float)) and np.isfinite(eta) and eta >= 0):
        raise ValueError(f"eta={eta!r}: expected a finite number >= 0")
    shape, n = A.shape[:-2], A.shape[-1]
    A = np.asarray(A, dtype=float).reshape((int(np.prod(shape)), n, n))
    m = A.shape[0]
    stable = np.zeros(m, dtype=bool)
    proved = np.zeros(m, dtype=bool)
    if n == 0:
        stable[:] = True
        proved[:] = True
        return stable.reshape(shape), proved.reshape(shape)
    step = max(_CHUNK_MIN, _CHUNK_BYTES // (8 * n * n * 24))
    for a in range(0, m, step):
        sl = slice(a, min(m, a + step))
        st, pr = _chunk(A[sl], float(eta))
        stable[sl], proved[sl] = st, pr
    return stable.reshape(shape), proved.reshape(shape)


def _chunk(A, eta):
    """``(stable, proved)`` of a chunk: the power certificate first
    (:func:`_power_verdicts`), the Stein certificate on the cells it leaves
    (:func:`_stein_verdicts`)."""
    m, n, _ = A.shape
    finite = np.all(np.isfinite(A.reshape(m, -1)), axis=1)
    stable = np.zeros(m, dtype=bool)
    proved = np.zeros(m, dtype=bool)
    with np.errstate(all="ignore"):
        fin = np.flatnonzero(finite)
        stable[fin], proved[fin] = _power_verdicts(A[fin], eta)
        rest = np.flatnonzero(~proved)
        if rest.size:
            stable[rest], proved[rest] = _stein_verdicts(A[rest], eta)
    return stable, proved


def _stein_verdicts(A, eta):
    """``(stable, proved)`` of a chunk by the Stein certificate alone
    (``stable`` by :func:`numpy.linalg.eig`); the cells not proved after
    :func:`_balance` are tried once more after :func:`_balance_osborne`."""
    m, n, _ = A.shape
    finite = np.all(np.isfinite(A.reshape(m, -1)), axis=1)
    A = np.where(finite[:, None, None], A, 0.0)
    with np.errstate(all="ignore"):
        stable, proved = _certify(_balance(A), finite, eta)
        again = np.flatnonzero(~proved & finite)
        if again.size:
            st2, pr2 = _certify(_balance_osborne(A[again]), finite[again], eta)
            proved[again] = pr2 & (st2 == stable[again])
    return stable, proved


def _certify(A, finite, eta):
    """The tests of the module notes on the (balanced) stack ``A``."""
    m, n, _ = A.shape
    P, lam, V, ok = _candidates(A)
    stable = np.max(np.abs(lam), axis=1) < 1.0
    ok &= finite
    P = np.where(ok[:, None, None], P, np.eye(n))
    S, e = _stein_margin(A, P, eta)
    e = np.where(np.isfinite(e), e, np.inf)
    # the shift: the error bound plus the Cholesky's own loss (item 3),
    # and 1/16 more; mu > e (tested) then proves S - e I > 0
    idx = np.arange(n)
    dS = np.abs(S[:, idx, idx])
    a = _gamma(n + 1) / (1.0 - _gamma(n + 1))
    loss = a * np.sum(dS, axis=1) + _gamma(1) * np.max(dS, axis=1)
    c = 1.0625 * (e + loss) + 4 * n * n * _TINY
    c = np.where(np.isfinite(c), c, 0.0)
    m_ok = ok & (_pd_margin(S, c) > e)
    proved = np.zeros(m, dtype=bool)
    st = m_ok & stable
    if np.any(st):
        Ps = P[st]
        dP = np.abs(Ps[:, idx, idx])
        cp = 1.0625 * (a * np.sum(dP, axis=1) + _gamma(1) * np.max(dP, axis=1)) \
            + 4 * n * n * _TINY
        proved[st] = _pd_margin(Ps, cp) > 0.0
    un = m_ok & ~stable
    if np.any(un):
        proved[un] = _negative_direction(P[un], lam[un], V[un])
    return stable, proved
