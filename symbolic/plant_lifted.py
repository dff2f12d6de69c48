"""The lifted human loop (``N > 1``): the closed form of the frame-rate
characteristic polynomial from exact integer tables, with its bound on the
relative rounding error.

Part of :mod:`symbolic.plants`, whose
:func:`~symbolic.plants.characteristic_coefficients` calls it through
``symbolic.plants._lifted_coefficients``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = []


@functools.lru_cache(maxsize=64)
def _merged_tables(chi_exps, N, nt, r, unit_kappa):
    """:func:`_lifted_tables` with the terms that evaluate to the same
    monomial merged (exact integer sums): the constant terms ``w^nt`` and
    ``-w^(nt-1)`` of ``chi`` folded into the weight, and, when every
    ``kappa_m(i) = 1`` (the path), the tick ``i`` too.  Returns ``(p0, q)``
    lists of ``(z_exponent, n_var, i, int)`` (``n_var`` the powers of the
    varying terms, ``i`` None when merged), zero weights dropped.
    """
    p0, q = _lifted_tables(chi_exps, N, nt, r)

    def merge(rows, drop_i):
        acc = {}
        for zexp, n, i, v in rows:
            key = (zexp, n[2:], None if drop_i else i)
            acc[key] = acc.get(key, 0) + (-v if n[1] % 2 else v)
        return tuple((z, nv, i, v) for (z, nv, i), v in sorted(
            acc.items(), key=lambda kv: (kv[0][0], kv[0][1], -1 if kv[0][2] is None
                                         else kv[0][2])) if v)

    return merge(p0, True), merge(q, unit_kappa)


@functools.lru_cache(maxsize=None)
def _cyclotomic(N):
    """The cyclotomic polynomial ``Phi_N`` (integer coefficients, lowest
    degree first), exactly: ``(x^N - 1) / prod_{d | N, d < N} Phi_d`` by
    exact division by monic integer polynomials (tested against sympy's
    ``cyclotomic_poly``)."""
    num = [-1] + [0] * (N - 1) + [1]
    for d in range(1, N):
        if N % d == 0:
            den = _cyclotomic(d)
            q = [0] * (len(num) - len(den) + 1)
            for i in range(len(q) - 1, -1, -1):  # monic divisor: integer quotient
                c = q[i] = num[i + len(den) - 1]
                for j, b in enumerate(den):
                    num[i + j] -= c * b
            if any(num[:len(den) - 1]):  # pragma: no cover (Phi_d divides x^N - 1)
                raise AssertionError(f"Phi_{d} does not divide x^{N} - 1")
            num = q
    return tuple(num)


@functools.lru_cache(maxsize=None)
def _reduction(N):
    """Rows ``x^j mod Phi_N`` for ``j < N`` (an ``(N, phi(N))`` list of
    Python integers): the remainder of ``sum_j v_j x^j`` is ``v @ R``."""
    phi = _cyclotomic(N)
    deg = len(phi) - 1
    rows, r = [], [1] + [0] * (deg - 1)
    for _ in range(N):
        rows.append(tuple(r))
        top = r[-1]  # x r = x (r_0 .. r_{deg-1}) minus top Phi_N (monic)
        r = [0] + r[:-1]
        r = [a - top * b for a, b in zip(r, phi)]
    return tuple(rows)


def _int_matrix(rows, bound):
    """``rows`` as an int64 array when every integer the caller forms stays
    within ``bound < 2^63`` (exact), else an object array of Python
    integers (exact, slower)."""
    return np.array(rows, dtype=np.int64 if bound < 2 ** 63 else object)


def _product_table(chi_exps, N):
    r"""The coefficients ``C_n`` of ``E(w) = prod_{k=1}^{N-1} chi(omega^k w)
    = sum_n C_n gamma^n w^{e(n)}`` (:func:`_lifted_tables`): a dict
    multi-index ``n`` -> Python integer (zeros included), in the order of
    the dynamic programming over ``k``.

    Exact, in integers: each ``C_n = sum_j v_j omega^j`` is held as its
    integer vector ``v`` in ``Z[x]/(x^N - 1)`` (``x = omega``), so that the
    factor ``omega^{k e_t}`` of a step is a cyclic shift of ``v`` (no
    rounding; every entry is a count of paths, ``sum_j v_j`` the multinomial
    coefficient of ``n``).  Every ``C_n`` is a rational integer (``E`` is
    invariant under the Galois automorphisms ``omega -> omega^g``, which
    permute the factors); this is not assumed but proved per entry: ``v``
    reduced modulo the cyclotomic polynomial ``Phi_N`` (monic, integer
    coefficients: an exact integer remainder, :func:`_cyclotomic`), the
    minimal polynomial of ``omega``, must be a constant, which is then
    ``C_n`` (``Z[omega] = Z[x]/(Phi_N)``); any other remainder raises.  The
    integers are int64 where the multinomial coefficients bound them below
    ``2^63``, else Python integers.

    (Until audit15 the DP ran in complex floating point and each entry was
    rounded and checked to ``1e-6 |C_n|``: that raised from ``N = 42`` on
    (three terms; ``N = 26`` with the arm's six), and above ``2^53`` it
    returned wrong integers without raising; tests/test_rounding_assumptions.py.
    The package's configurations have ``N <= 10``, where both agree.)
    """
    T = len(chi_exps)
    # the largest multinomial coefficient of N - 1 over T terms bounds every
    # entry of every v (entries are non-negative path counts)
    q_, r_ = divmod(N - 1, T)
    top = math.factorial(N - 1) // (math.factorial(q_ + 1) ** r_
                                     * math.factorial(q_) ** (T - r_))
    R = _reduction(N)
    rmax = max(abs(x) for row in R for x in row)
    dt = np.int64 if top < 2 ** 62 else object
    index = [(0,) * T]
    V = np.zeros((1, N), dtype=dt)
    V[0, 0] = 1
    for k in range(1, N):
        new = {}
        tgt = [[] for _ in range(T)]
        for n in index:  # the same multi-index order as the former float DP
            for t in range(T):
                m = n[:t] + (n[t] + 1,) + n[t + 1:]
                tgt[t].append(new.setdefault(m, len(new)))
        Vn = np.zeros((len(new), N), dtype=dt)
        for t, e in enumerate(chi_exps):
            # v omega^{k e}: x^j -> x^{j + k e mod N}; each t's targets distinct
            Vn[tgt[t]] += np.roll(V, (k * e) % N, axis=1)
        index, V = list(new), Vn
    # remainders modulo Phi_N: |v @ R| <= (sum_j v_j) max |R| <= top rmax
    Rm = _int_matrix(R, top * rmax if dt is np.int64 else 2 ** 63)
    rem = (V if Rm.dtype == V.dtype else V.astype(object)) @ Rm
    if np.any(rem[:, 1:] != 0):  # pragma: no cover (a bug: C_n is an integer)
        raise AssertionError("lifted table entry is not a rational integer")
    return {n: int(c) for n, c in zip(index, rem[:, 0])}


@functools.lru_cache(maxsize=64)
def _lifted_tables(chi_exps, N, nt, r):
    r"""Integer tables of the lifted polynomial (see :func:`_lifted_coefficients`).

    ``chi_exps`` the exponents ``e_t`` of the formal terms ``gamma_t w^{e_t}``
    of the tick-rate polynomial ``chi``; ``E(w) = prod_{k=1}^{N-1} chi(omega^k
    w) = sum_n C_n gamma^n w^{e(n)}`` over multi-indices ``n`` (``sum n_t =
    N - 1``), ``omega = exp(2 pi i / N)``, by dynamic programming over ``k``
    (:func:`_product_table`), exact.

    Returns ``(p0, q)``: lists of ``(z_exponent, n, i, int)``, ``i`` the tick
    of the frame (``None`` for ``p0``), with the sign ``(-1)^{(N-1) nt}``
    included.
    """
    return _table_rows(_product_table(chi_exps, N), chi_exps, N, nt, r)


def _table_rows(E, chi_exps, N, nt, r):
    """The rows ``(p0, q)`` of :func:`_lifted_tables` from the product's
    table ``E`` (multi-index -> integer ``C_n``, :func:`_product_table`)."""
    sign = -1 if ((N - 1) * nt) % 2 else 1
    E = {n: v for n, v in E.items() if v}
    expo = {n: sum(c * e for c, e in zip(n, chi_exps)) for n in E}
    p0 = {}
    for n, v in E.items():
        for t, e in enumerate(chi_exps):
            m = n[:t] + (n[t] + 1,) + n[t + 1:]
            p0[m] = p0.get(m, 0) + v
    p0_rows = []
    for n, v in p0.items():
        e = sum(c * x for c, x in zip(n, chi_exps))
        if v == 0:
            continue
        if e % N:  # pragma: no cover (a bug: p0 is a polynomial in w^N)
            raise AssertionError("lifted p0 has a term off the lattice w^N")
        p0_rows.append((e // N, n, None, sign * v))
    q_rows = []
    for n, v in E.items():
        for i in range(N):  # K(w) = sum_i kappa_i w^(N-1-i)
            e = r + 1 + (N - 1 - i) + expo[n]
            if e % N == 0:
                q_rows.append((e // N - 1, n, i, sign * v))
    return tuple(p0_rows), tuple(q_rows)


def _monomials(gam, sub):
    """``mono(nv)``: the product of ``gam[t] ** nv[t - 2]`` over the varying
    terms ``t >= 2`` (arrays of shape ``sub``), each power built once by
    repeated multiplication and kept for the later monomials."""
    pw = {}

    def power(t, k):
        if (t, k) not in pw:
            pw[t, k] = np.ones(sub) if k == 0 else power(t, k - 1) * gam[t]
        return pw[t, k]

    def mono(nv):
        out = np.ones(sub)
        for t, k in enumerate(nv, start=2):
            if k:
                out = out * power(t, k)
        return out

    return mono


#: Rows times cells (the human terms' shape) evaluated in one block by
#: :func:`_row_sums`; above it (a map whose human terms vary per cell) the
#: row loop, whose numpy work then outweighs its per-row calls.
_ROW_BLOCK = 1 << 14


@functools.lru_cache(maxsize=256)
def _row_plan(rows, n, offset):
    """The fixed part of :func:`_row_sums` for one table, read-only arrays
    ``(K, ticks, v, used, slots, count)``, or None (the loop's cases).

    ``K`` the rows' powers ``(R, terms)``, ``ticks`` their ``i`` (None
    when merged), ``v`` their weights, ``used`` the columns with a term,
    ``slots`` ``(columns, depth)``: the row of each column's ``j``-th term
    in the rows' order, ``R`` (a zero row) past its last; ``count`` the
    terms per column."""
    R = len(rows)
    if R == 0:
        return None
    ticks = [i for _, _, i, _ in rows]
    has_i = ticks[0] is not None
    if any((i is not None) != has_i for i in ticks):
        return None
    vs = [v for _, _, _, v in rows]
    if any(abs(v) >= 2 ** 53 for v in vs):
        return None
    K = np.array([nn for _, nn, _, _ in rows], dtype=np.intp).reshape(R, len(rows[0][1]))
    cols = [n - (zexp + offset) for zexp, _, _, _ in rows]
    per = {}
    for r, c in enumerate(cols):
        per.setdefault(c, []).append(r)
    used = np.array(sorted(per), dtype=np.intp)
    depth = max(len(v) for v in per.values())
    slots = np.full((used.size, depth), R, dtype=np.intp)
    for a, c in enumerate(used.tolist()):
        slots[a, :len(per[c])] = per[c]
    count = np.bincount(np.array(cols, dtype=np.intp), minlength=n + 1).astype(np.int64)
    out = (K, np.array(ticks, dtype=np.intp) if has_i else None,
           np.array(vs, dtype=float), used, slots, count)
    for a in out:
        if a is not None:
            a.setflags(write=False)
    return out


def _row_sums(rows, gam, sub, n, offset, kmb=None):
    """The column sums of :func:`_lifted_coefficients`' row loop in one block.

    ``S[..., n - (zexp + offset)] += v * mono(nn)`` (``v * (mono(nn) *
    kmb[..., i])`` where ``i`` is not None) over ``rows`` in their order,
    with ``|term|`` summed into ``M`` and the terms counted, as the loop
    does, bitwise: each monomial is the loop's product (the powers
    ``g^k = (g^(k-1)) g`` of :func:`_monomials`, multiplied in increasing
    ``t``, with a factor 1.0 where a row has no power of ``t``: exact), each
    term the same product with ``v`` (an integer below ``2^53``: exact in
    float64), and each column's terms added to ``+0`` one at a time in the
    rows' order (step ``j`` adds every column's ``j``-th term, or ``+0``
    past its last: exact, as a sum started at ``+0`` is never ``-0``).  Returns ``(S, M, count)``, or None where the
    loop must do it: a weight of ``2^53`` or more, rows with and without a
    tick ``i``, or more than :data:`_ROW_BLOCK` rows times cells (the
    package's tables and a map's scalar human terms are within all three).
    """
    if len(rows) * math.prod(sub) > _ROW_BLOCK:
        return None
    plan = _row_plan(rows, n, offset)
    if plan is None:
        return None
    K, ticks, vs, used, slots, count = plan
    R = K.shape[0]
    out = np.ones((R,) + sub)
    for t in range(K.shape[1]):
        kt = K[:, t]
        top = int(kt.max())
        if top == 0:
            continue
        g = gam[t + 2]
        table = [np.ones(sub)]
        for _ in range(top):
            table.append(table[-1] * g)
        out = out * np.stack(table)[kt]
    if ticks is not None:
        out = out * np.moveaxis(kmb, -1, 0)[ticks]
    terms = np.zeros((R + 1,) + sub)
    np.multiply(vs.reshape((R,) + (1,) * len(sub)), out, out=terms[:R])
    sums = []
    for blk in (terms, np.abs(terms)):
        g = blk[slots]  # (columns, depth) + sub
        acc = np.zeros((used.size,) + sub)
        for j in range(slots.shape[1]):
            acc = acc + g[:, j]
        full = np.zeros(sub + (n + 1,))
        full[..., used] = np.moveaxis(acc, 0, -1)
        sums.append(full)
    return sums[0], sums[1], count


def _lifted_coefficients(st, Ta, Th, km, arm_T, shape, narrow=False, bound=True, inputs=None,
                         absolute=False):
    r"""Characteristic coefficients of the lifted (``N > 1``) human loop.

    The tick-rate loop without the fixture, ``x[k+1] = M x[k] + b u[k]``, has
    ``chi(w) = det(w I - M) = w^{d+m}(w - 1) + T h kappa_h w^{m-d_h}
    (+ T beta_h kappa_h (c_0 w^m + c_1 w^{m-1} + c_2 w^{m-2})`` with the arm),
    and the fixture's input reaches the held sample ``e[k - l]`` through
    ``c^T (w I - M)^{-1} b = -T a w^{m-l} / chi(w)`` (``l = L N`` when the
    sample is read from the error line, else 0 and a frame register of ``L``
    states follows).  Lifting to the frame (``z = w^N``, ``A = M^N + G c^T``,
    ``G = sum_i kappa_m(i) M^{N-1-i} b``), with ``s_k = omega^k w``:

    .. math::

        \det(zI - M^N) = p_0(z) = (-1)^{(N-1) n_t} \prod_{k=0}^{N-1} \chi(s_k),

        c^T (zI - M^N)^{-1} G = \frac{1}{N z} \sum_k s_k\,
            \frac{-T a\, s_k^{m-l}}{\chi(s_k)} K(s_k),
        \qquad K(w) = \sum_i \kappa_m(i)\, w^{N-1-i}

    (from ``(zI - M^N)^{-1} = (N z)^{-1} sum_k s_k (s_k I - M)^{-1}`` and
    ``c^T (sI - M)^{-1} M^j b = s^j c^T (sI - M)^{-1} b`` minus a polynomial
    of degree ``< j`` that the sum over ``k`` removes), so by the matrix
    determinant lemma

    .. math::

        P(z) = z^{L'} p_0(z) + T a\, Q(z), \qquad
        Q(z) = (-1)^{(N-1) n_t} \sum_{N | e} F_e\, z^{e/N - 1},
        \quad F(w) = w^{m-l+1} K(w) \prod_{k=1}^{N-1} \chi(s_k)

    (``L'`` the frame register).  The products are expanded over formal
    monomials with exact integer weights (:func:`_lifted_tables`), so every
    coefficient is a short sum of products of the parameters: no
    cancellation of large terms, exact zeros where the structure has them.
    Tested against ``det(zI - A)`` of :func:`plant_arrays`.

    ``inputs`` (optional): the inputs' own errors, ``dict(Ta=rel, Th=abs,
    km=abs or None, arm=tuple of abs or None)`` (``T a``'s relative error,
    absolute bounds of ``T h kappa_h``, of each ``kappa_m(i)`` and of each
    arm term).  Each term is a product ``v prod_t gamma_t^{n_t}
    kappa_m(i)``, so its error from the inputs is at most the same
    product of ``|gamma_t| + d gamma_t`` and ``|kappa_m(i)| + d kappa``
    minus the product of the magnitudes; the bound then holds for the
    coefficients of the exact parameters, not only of the gains as
    computed (a rotation factor near zero has no relative bound, audit6).
    ``absolute``: the bound as an absolute error of each coefficient (no
    division by ``|c|``: finite where a sum cancels to 0).

    Returns ``(coef, relerr)``: coefficients (``shape + (n + 1,)``, highest
    power first) and a bound on the relative rounding error of each (the
    sum of the terms' magnitudes times ``(terms + N + 6) eps``, over the
    coefficient; 0 where the coefficient is 0).  With ``narrow``: only the
    columns that have a term, ``((cols, values, n + 1), relerr)`` with
    ``values`` and ``relerr`` of shape ``shape + (cols.size,)`` (every other
    coefficient is an exact 0; the values are the dense result's, bitwise);
    with ``narrow`` and ``bound="max"`` the bound is one value (a 0-d array)
    not below the per-cell bound's largest over cells and columns, computed
    column by column (:func:`_narrow_max`; the values bitwise the same).
    """
    N, L = st.sensor_ticks, st.latency_frames
    dh, m, nt, n = st.human_delay_ticks, st.error_line, st.n_tick, st.n_states
    fl = st.frame_line
    ell = L * N if st.merged else 0
    # formal terms of chi: w^nt, -w^(nt-1), Th w^(m-dh), arm terms
    exps = [nt, nt - 1, m - dh]
    gam = [1.0, -1.0, Th]
    if arm_T is not None:
        for j, g in enumerate(arm_T):
            exps.append(m - j)
            gam.append(g)
    unit = bool(np.all(np.asarray(km) == 1.0))
    p0_rows, q_rows = _merged_tables(tuple(exps), N, nt, m - ell, unit)
    # p0 and Q depend on the human (and arm) terms only: evaluated at their
    # own broadcast shape, then P = z^L' p0 + T a Q over the full shape
    gam = [_compact(np.asarray(g, dtype=float)) for g in gam]
    km = _compact(np.asarray(km, dtype=float))
    sub = np.broadcast_shapes(*(g.shape for g in gam[2:]), km.shape[:-1])
    gam = [np.broadcast_to(g, sub) for g in gam]
    mono = _monomials(gam, sub)  # powers of the varying terms (t >= 2)

    kmb = np.broadcast_to(km, sub + km.shape[-1:])
    # the rows in one block each where they are few (bitwise the loop below)
    blk_p = _row_sums(p0_rows, gam, sub, n, fl)
    blk_q = _row_sums(q_rows, gam, sub, n, 0, kmb=kmb) if blk_p is not None else None
    if blk_q is not None:
        (p0, p0mag, c_p), (Q, Qmag, c_q) = blk_p, blk_q
        count = c_p + c_q
    else:
        p0 = np.zeros(sub + (n + 1,))
        p0mag = np.zeros(sub + (n + 1,))
        Q = np.zeros(sub + (n + 1,))
        Qmag = np.zeros(sub + (n + 1,))
        count = np.zeros(n + 1, dtype=np.int64)
        for zexp, nn, _, v in p0_rows:
            term = v * mono(nn)
            col = n - (zexp + fl)
            p0[..., col] += term
            p0mag[..., col] += np.abs(term)
            count[col] += 1
        for zexp, nn, i, v in q_rows:
            term = v * mono(nn) if i is None else v * (mono(nn) * kmb[..., i])
            col = n - zexp
            Q[..., col] += term
            Qmag[..., col] += np.abs(term)
            count[col] += 1
    hi, rel_in = None, 0.0
    if inputs is not None:
        # every term is a product of at most N of the varying gammas, one
        # kappa_m and T a: a relative bound of its inputs' error where every
        # input has one (no kappa near zero), else the sums of magnitudes
        # with every input at its bound
        r_km = 0.0
        if inputs.get("km") is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                q = _compact(np.asarray(inputs["km"])) / np.abs(_compact(np.asarray(km)))
            r_km = float(np.max(np.where(np.isnan(q), np.inf, q), initial=0.0))
        r_g = max(float(inputs.get("Th_rel", np.inf)), float(inputs.get("arm_rel", 0.0)))
        if max(r_km, r_g, float(inputs["Ta"])) < 1e-6:
            rel_in = 1.01 * ((1.0 + inputs["Ta"]) * (1.0 + r_g) ** N * (1.0 + r_km) - 1.0)
        else:
            hi = _input_bound(inputs, gam, km, sub, p0_rows, q_rows, n, fl)
    Ta = np.asarray(Ta, dtype=float)
    nzc = np.flatnonzero(count)
    if narrow and bound == "max" and hi is None:
        # (the inputs' relative error in its k; at their bounds: the per-cell code)
        return _narrow_max(nzc, p0, p0mag, Q, Qmag, count, Ta, N, shape, n, rel_in)
    # only the columns with a term (the rest are exact zeros): p0 + Ta Q
    # there, in one (columns, cells) block, scattered into the dense result
    p0c = np.moveaxis(p0[..., nzc], -1, 0)
    Qc = np.moveaxis(Q[..., nzc], -1, 0)
    cnz = Ta[None] * Qc
    cnz = np.add(p0c, cnz, out=cnz)  # p0c + Ta Q, (columns,) + shape
    # the bound (k m) / |c|, m = p0mag + |Ta| Qmag, in place: the same
    # operations on the same operands as that expression (bitwise)
    mnz = np.multiply(np.abs(Ta)[None], np.moveaxis(Qmag[..., nzc], -1, 0))
    mnz = np.add(np.moveaxis(p0mag[..., nzc], -1, 0), mnz, out=mnz)
    zero = mnz == 0
    zero &= cnz == 0  # exact zeros (0/0 below): 0; a cancelled sum stays inf
    kc = ((count[nzc] + N + 6) * np.finfo(float).eps).reshape((-1,) + (1,) * (cnz.ndim - 1))
    if rel_in:
        kc = kc + rel_in
    if hi is not None:
        # the magnitudes at the inputs' bounds, m_hi >= m, and the inputs'
        # error m_hi - m (its own rounding inside the one more eps of kc)
        eps = np.finfo(float).eps
        p0h, Qh = hi
        mhi = np.abs(Ta)[None] * (1.0 + inputs["Ta"]) * np.moveaxis(Qh[..., nzc], -1, 0)
        mhi = mhi + np.moveaxis(p0h[..., nzc], -1, 0)
        # kc m_hi >= kc m bounds the sum's rounding, and another kc m_hi the
        # rounding of the two computed sums of magnitudes in m_hi - m
        with np.errstate(invalid="ignore"):
            mnz = (2.0 * kc + eps) * mhi + (mhi - mnz)
        kc = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        rnz = np.multiply(kc, mnz, out=mnz)
        if not absolute:
            rnz = np.divide(rnz, np.abs(cnz), out=rnz)
    if zero.any():
        rnz[zero] = 0.0
    full = np.broadcast_shapes(shape, cnz.shape[1:])
    if narrow:
        if nzc[0] != 0:  # pragma: no cover (the monic term always has a term)
            raise AssertionError("lifted polynomial without its leading term")
        # (columns,) + shape blocks seen as shape + (columns,): each column
        # contiguous (the routes read the coefficients column by column);
        # cnz is this call's own array: used as it is when it has that shape
        if cnz.shape == (nzc.size,) + full:
            vals = cnz
        else:
            vals = np.array(np.broadcast_to(cnz, (nzc.size,) + full))
        vals[0] = 1.0
        relv = np.broadcast_to(rnz, (nzc.size,) + full)
        return (nzc, np.moveaxis(vals, 0, -1), n + 1), np.moveaxis(relv, 0, -1)
    coef = np.zeros(full + (n + 1,))
    rel = np.zeros(full + (n + 1,))
    coef[..., nzc] = np.moveaxis(np.broadcast_to(cnz, (nzc.size,) + full), 0, -1)
    rel[..., nzc] = np.moveaxis(np.broadcast_to(rnz, (nzc.size,) + full), 0, -1)
    coef[..., 0] = 1.0  # monic (exact: the single term w^(N nt))
    return coef, rel


def _narrow_max(nzc, p0, p0mag, Q, Qmag, count, Ta, N, shape, n, rel_in=0.0):
    r"""The ``narrow`` result of :func:`_lifted_coefficients` with the bound's
    largest value only (``bound="max"``), one column at a time.

    The values are the per-cell code's, bitwise (``c = p0 + T a Q``, the same
    operations on the same operands); the bound ``rel = k (p0mag + |T a|
    Qmag) / |c|`` (``k = (terms + N + 6) eps``, exact zeros 0) is its
    largest value over cells and columns, found per column by the column's
    kind (the README path/human map's 21 columns are 8 of the first kind and
    13 of the second, none mixed):

    * no ``Q`` term (``Q = Qmag = 0`` over the human terms' shape) and ``T a``
      finite: ``c = p0 + T a 0 = p0`` exactly (``p0`` is never ``-0``: its
      sums start from ``+0``) and ``rel = k p0mag / |p0|``, the same value in
      every cell: computed once on the human terms' shape (bitwise the
      per-cell values);
    * no ``p0`` term (``p0 = p0mag = 0``), ``T a`` finite and not all zero,
      every product in range (below): ``c = 0 + T a Q`` per cell, and every
      cell's computed ``rel = fl(fl(k fl(|t| M)) / |fl(t q)|)`` (``t = T a
      != 0``, ``M = Qmag``, ``q = Q``; 0 at ``t = 0``, where it is 0/0) lies
      below ``k M / |q| (1 + u)^3 / (1 - u)`` (``u = eps / 2``, each
      operation's rounding, no underflow or overflow), so ``fl(fl(k M) / |q|)
      (1 + 16 eps)`` rounded (at least ``k M/|q| (1 - u)^3 (1 + 16 eps)``)
      bounds it, without the per-cell bound (in the last bits above the
      per-cell maximum, never below it; ``inf`` where ``q = 0 < M``, as the
      per-cell sum cancelled to 0).  In range: ``|t| M``, ``|t q|`` and their
      products with ``k`` normal for the smallest nonzero ``|t|`` and finite
      for the largest (checked, else the per-cell code);
    * any other column: the per-cell code, into the result, with two buffers
      of one column reused.

    The columns' kinds and bounds are found on the human terms' shape, every
    column at once.  On the README path/human map (40 000 cells, 21 columns)
    this takes 0.32 ms (CPU, min of 40) where the per-cell code's (columns,
    cells) passes and temporaries, 6.7 MB each, took 2.9-4.1 ms; the bound
    there is 18 ulp above that code's maximum (0x1.1000000000012p-48 against
    0x1.1000000000000p-48), and up to 6.5e-14 above it relative on random
    lifted designs whose human terms vary with the cells (the ``T a = 0``
    row's cells, 0 in the per-cell code, count with their human terms'
    ``k M / |q|``)."""
    if nzc[0] != 0:  # pragma: no cover (the monic term always has a term)
        raise AssertionError("lifted polynomial without its leading term")
    sub = p0.shape[:-1]
    full = np.broadcast_shapes(shape, Ta.shape, sub)
    vals = np.empty((nzc.size,) + full)
    eps = np.finfo(float).eps
    kc = (count[nzc] + N + 6) * eps + rel_in  # rel_in: the inputs' (audit6)
    aTa = np.abs(Ta)
    finite = bool(np.all(np.isfinite(Ta)))
    t_hi = float(aTa.max(initial=0.0))
    t_lo = float(np.where(aTa > 0, aTa, np.inf).min(initial=np.inf))
    # the columns' kinds and their bounds, every column at once ((columns,) +
    # the human terms' shape)
    qc, Mc = np.moveaxis(Q[..., nzc], -1, 0), np.moveaxis(Qmag[..., nzc], -1, 0)
    pc, Pc = np.moveaxis(p0[..., nzc], -1, 0), np.moveaxis(p0mag[..., nzc], -1, 0)
    ax = tuple(range(1, qc.ndim))
    kcs = kc.reshape((-1,) + (1,) * len(sub))
    no_q = finite & ~(qc.any(axis=ax) | Mc.any(axis=ax))
    no_p = finite & (t_hi > 0) & ~(pc.any(axis=ax) | Pc.any(axis=ax))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        # no Q term: k p0mag / |p0| (exact zeros 0), the per-cell values
        r_p = np.multiply(kcs, Pc) / np.abs(pc)
        top_p = np.where((Pc == 0) & (pc == 0), 0.0, r_p).max(axis=ax, initial=-np.inf)
        # no p0 term: k M / |q| (1 + 16 eps) above every cell's value, in range
        aq = np.abs(qc)
        r_q = np.where(Mc == 0, 0.0, np.multiply(kcs, Mc) / aq * (1.0 + 16.0 * eps))
        big = np.maximum(Mc, aq).max(axis=ax, initial=0.0)
        small = np.minimum(np.where(Mc > 0, Mc, np.inf), np.where(aq > 0, aq, np.inf)
                           ).min(axis=ax, initial=np.inf)
        rmin = np.where(r_q > 0, r_q, np.inf).min(axis=ax, initial=np.inf)
        no_p &= ((t_hi * big * (1.0 + 16.0 * eps) < 1e300) & (t_lo * small > 2.0 ** -900)
                 & (rmin > 2.0 ** -900))
        top_q = r_q.max(axis=ax, initial=-np.inf)
    w = a = None
    worst = None
    with np.errstate(divide="ignore", invalid="ignore", over="ignore", under="ignore"):
        for i, col in enumerate(nzc):
            c = vals[i, ...]  # a view (0-d too)
            q, M, p, P = qc[i], Mc[i], pc[i], Pc[i]
            top = None
            if no_q[i]:  # c = p0 in every cell
                c[...] = p
                top = top_p[i]
            elif no_p[i]:
                np.multiply(Ta, q, out=c)
                np.add(p, c, out=c)  # 0 + T a Q: the per-cell sum (+0, not -0)
                top = top_q[i]
            if top is None:  # the per-cell code
                if w is None:
                    w, a = np.empty(full), np.empty(full)
                np.multiply(Ta, q, out=c)
                np.add(p, c, out=c)
                np.multiply(aTa, M, out=w)
                np.add(P, w, out=w)
                mz = None
                if not np.all(w):  # exact zeros of the bound's numerator
                    mz = w == 0
                np.multiply(kc[i], w, out=w)
                np.abs(c, out=a)
                np.divide(w, a, out=w)
                if mz is not None:
                    mz &= c == 0  # exact zeros (0/0): 0; a cancelled sum stays inf
                    w[mz] = 0.0
                top = w.max()
            worst = top if worst is None else np.maximum(worst, top)  # nan stays nan
    vals[0] = 1.0
    return (nzc, np.moveaxis(vals, 0, -1), n + 1), np.asarray(worst)


def _input_bound(inputs, gam, km, sub, p0_rows, q_rows, n, fl):
    """The sums of the terms' magnitudes of :func:`_lifted_coefficients`
    with each input at the upper end of its error: ``|gamma_t| + d gamma_t``
    (``d gamma`` from ``inputs``: the human's and the arm's absolute bounds,
    0 for the constant ``1``, ``-1``), ``|kappa_m(i)| + d kappa_i``.
    Returns ``(p0_hi, Q_hi)`` (``sub + (n + 1,)``), rounded upwards by the
    caller."""
    arm = inputs.get("arm") or ()
    dg = [_compact(np.asarray(inputs["Th"], dtype=float))] + [
        _compact(np.asarray(e, dtype=float)) for e in arm]
    dk = inputs.get("km")
    dk = None if dk is None else _compact(np.asarray(dk, dtype=float))
    sub = np.broadcast_shapes(sub, *(e.shape for e in dg),
                              *(() if dk is None else (dk.shape[:-1],)))
    ghi = [np.abs(g) for g in gam]
    for t, e in enumerate(dg, start=2):
        ghi[t] = np.broadcast_to(ghi[t] + np.abs(e), sub)
    khi = np.abs(np.broadcast_to(km, sub + km.shape[-1:]))
    if dk is not None:
        khi = khi + np.broadcast_to(dk, khi.shape)
    mono = _monomials(ghi, sub)

    p0h = np.zeros(sub + (n + 1,))
    Qh = np.zeros(sub + (n + 1,))
    for zexp, nn, _, v in p0_rows:
        p0h[..., n - (zexp + fl)] += abs(v) * mono(nn)
    for zexp, nn, i, v in q_rows:
        t = abs(v) * mono(nn) if i is None else abs(v) * (mono(nn) * khi[..., i])
        Qh[..., n - zexp] += t
    return p0h, Qh


def _compact(a):
    """``a`` without its broadcast (zero-stride) extent: size 1 on those axes,
    so that products stay small and broadcast later."""
    a = np.asarray(a)
    return a[tuple(slice(0, 1) if (st == 0 and n > 1) else slice(None)
                   for st, n in zip(a.strides, a.shape))]
