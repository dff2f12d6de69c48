r"""The periodic tick model of a parameter box: :func:`tick_family`.

The phase matrices of one sensor frame, with parameters that change at every
servo tick inside a box, and the range of the cone's rotation factor under a
time-varying force (:func:`sin_difference_range`, :func:`mean_cos_range`);
described in :mod:`analysis.tickwise`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


_EPS = np.finfo(float).eps

_FP_FACTOR = 64.0

#: Relative fit tolerance of the phase matrices' Bernstein form: the
#: rounding level at which :func:`analysis.lmi.bernstein_polytope` takes a
#: form as exact (its ``_ROUNDING_RTOL``).  With 1e-9 a parameter whose
#: effect on the matrices is below 1e-9 of them (a box c_tau in [0, 1e-9])
#: got degree 0, whose fit then missed by more than the rounding level, and
#: the family raised "not polynomial" (audit7's crash, audit9).
_FIT_RTOL = 1e-12


def _check_rectangle(dlo, dhi, alo, ahi):
    vals = [float(x) for x in (dlo, dhi, alo, ahi)]
    if not all(math.isfinite(x) for x in vals) or vals[0] > vals[1] \
            or vals[2] > vals[3] or vals[2] <= 0.0:
        raise ValueError(
            f"turn rectangle Delta in [{dlo:g}, {dhi:g}], alpha in [{alo:g}, "
            f"{ahi:g}] must be finite with lo <= hi and alpha > 0 (rad)")
    return vals


def sin_difference_range(dlo, dhi, alo, ahi):
    """Exact range of ``q = sin(Delta + alpha) - sin(Delta)`` on a rectangle.

    The extremes of a smooth function on a rectangle lie at its corners, at
    stationary points on its edges (``cos(Delta + alpha) = 0`` on an edge
    ``Delta = const``; ``sin(Delta + alpha / 2) = 0`` on an edge
    ``alpha = const``) or inside (both); all are enumerated in closed form.

    Parameters
    ----------
    dlo, dhi : float
        Range of the turn ``Delta`` (rad).
    alo, ahi : float
        Range of ``alpha > 0`` (rad).

    Returns
    -------
    (float, float)
        ``(min q, max q)``, evaluated in floating point at the computed
        candidates: each end within about ``1e-14`` of the exact one, on
        either side (:func:`tick_family` widens them outward by a bound of
        that rounding, :func:`_widened_ranges`).

    Examples
    --------
    >>> lo, hi = sin_difference_range(0.0, 0.3, 0.01, 0.03)
    >>> round(lo, 12) == round(math.sin(0.31) - math.sin(0.3), 12), hi == math.sin(0.03)
    (True, True)
    """
    dlo, dhi, alo, ahi = _check_rectangle(dlo, dhi, alo, ahi)
    pts = [(d, a) for d in (dlo, dhi) for a in (alo, ahi)]
    # edges Delta = const: cos(Delta + alpha) = 0
    for d in (dlo, dhi):
        j0 = math.ceil((d + alo - math.pi / 2) / math.pi)
        j1 = math.floor((d + ahi - math.pi / 2) / math.pi)
        pts += [(d, math.pi / 2 + j * math.pi - d) for j in range(j0, j1 + 1)]
    # edges alpha = const: sin(Delta + alpha/2) = 0, i.e. Delta = j pi - alpha/2
    for a in (alo, ahi):
        j0 = math.ceil((dlo + a / 2) / math.pi)
        j1 = math.floor((dhi + a / 2) / math.pi)
        pts += [(j * math.pi - a / 2, a) for j in range(j0, j1 + 1)]
    # inside: cos(Delta + alpha) = cos(Delta) = 0, alpha a multiple of pi
    for m in range(math.ceil(alo / math.pi), math.floor(ahi / math.pi) + 1):
        a = m * math.pi
        for j in range(math.ceil((dlo - math.pi / 2) / math.pi),
                       math.floor((dhi - math.pi / 2) / math.pi) + 1):
            pts.append((math.pi / 2 + j * math.pi, a))
    vals = [math.sin(d + a) - math.sin(d) for d, a in pts
            if dlo <= d <= dhi and alo <= a <= ahi]
    return min(vals), max(vals)


def mean_cos_range(dlo, dhi, alo, ahi):
    """Range of ``kappa = (sin(Delta + alpha) - sin(Delta)) / alpha``.

    ``kappa`` is the mean of ``cos`` over ``[Delta, Delta + alpha]``.  When
    ``0 <= Delta`` and ``Delta + alpha <= pi`` (``cos`` decreasing there) it
    decreases in both arguments: the range is exact,
    ``(kappa(dhi, ahi), kappa(dlo, alo))``.  Otherwise the mean lies between
    the smallest and the largest ``cos`` on ``[dlo, dhi + ahi]``: a sound,
    wider enclosure.

    Parameters
    ----------
    dlo, dhi, alo, ahi : float
        As for :func:`sin_difference_range` (rad).

    Returns
    -------
    (float, float)

    Examples
    --------
    >>> lo, hi = mean_cos_range(0.0, 0.3, 0.01, 0.03)
    >>> round(hi, 12) == round(math.sin(0.01) / 0.01, 12)
    True
    """
    dlo, dhi, alo, ahi = _check_rectangle(dlo, dhi, alo, ahi)

    def kappa(d, a):
        return (math.sin(d + a) - math.sin(d)) / a

    if dlo >= 0.0 and dhi + ahi <= math.pi:
        return kappa(dhi, ahi), kappa(dlo, alo)
    lo_t, hi_t = dlo, dhi + ahi
    cands = [math.cos(lo_t), math.cos(hi_t)]
    cands += [math.cos(j * math.pi) for j in range(math.ceil(lo_t / math.pi),
                                                   math.floor(hi_t / math.pi) + 1)]
    return min(cands), max(cands)


def _widened_ranges(dlo, dhi, alo, ahi):
    """``(q_lo, q_hi), (k_lo, k_hi)``: :func:`sin_difference_range` and
    :func:`mean_cos_range` widened outward by bounds of their floating-point
    evaluation (audit7's "not done", audit9), for a rectangle that is not a
    point.

    The rectangle first, outward by ``4 u`` relative (``u = eps/2``): its
    corners ``A c F T`` are three roundings of the exact products.  A
    value ``v = fl(fl(sin(fl(D + a))) - fl(sin(D)))`` at a candidate point is
    within ``u |D + a| + 2 eps min(1, |D| + |a|) + u |v|`` of ``sin(D + a)
    - sin(D)`` there (the sum's rounding moves the argument by ``u |D +
    a|``, ``|cos| <= 1``; ``math.sin`` within one ulp of its value, at most
    ``eps |sin x| <= eps min(1, |x|)``; the difference's rounding);
    a stationary point's computed location is off by at most ``e = eps (2
    (|D| + |a|) + 4)``, where the function's gradient along the edge
    vanishes, so its value by at most ``e^2`` (``|f''| <= 2``).  Each end
    moves out by ``u (|D| + |a| + |v|) + 2 eps min(1, |D| + |a|) + e^2``
    with the largest magnitudes; ``kappa = q / a`` by that over ``a_lo`` plus ``u |kappa|``,
    and the enclosure branch (cosines at the interval's ends and at
    multiples of pi) by ``eps (|D| + |a| + 3)``.  The vertex count is that
    of the unwidened ranges (an interval stays an interval).
    """
    u = _EPS / 2.0
    dlo, dhi = dlo - 4 * u * abs(dlo), dhi + 4 * u * abs(dhi)
    alo, ahi = alo - 4 * u * abs(alo), ahi + 4 * u * abs(ahi)
    mag = max(abs(dlo), abs(dhi)) + max(abs(alo), abs(ahi))
    e2 = (_EPS * (2.0 * mag + 4.0)) ** 2
    q_lo, q_hi = sin_difference_range(dlo, dhi, alo, ahi)
    wq = u * (mag + max(abs(q_lo), abs(q_hi))) + 2.0 * _EPS * min(1.0, mag) + e2
    k_lo, k_hi = mean_cos_range(dlo, dhi, alo, ahi)
    wk = max(wq / alo + u * max(abs(k_lo), abs(k_hi)), _EPS * (mag + 3.0)) + e2
    return (q_lo - wq, q_hi + wq), (k_lo - wk, k_hi + wk)


def _tick_blocks(st, T, be, gm, gh):
    """Batched tick blocks ``(M, b)``: ``v = be e + gm x_h - gh e[k - d_h]``.

    ``gm``, ``gh``: arrays (K,); the layout of :func:`symbolic.plant_arrays`
    (``symbolic.plants._assemble``), written out for one tick.
    """
    K = gm.shape[0]
    d, nt = st.servo_delay_ticks, st.n_tick
    vrow = np.zeros((K, nt))
    vrow[:, 0] = be
    if st.human_delay_ticks or np.any(gh):
        vrow[:, st.human_index] -= gh
    M = np.zeros((K, nt, nt))
    b = np.zeros((K, nt))
    if d == 0:
        M[:, 0, :] = T * vrow
        M[:, 0, 0] += 1.0
        b[:, 0] = T * gm
    else:
        M[:, 0, 0] = 1.0
        M[:, 0, d] = T
        M[:, 1, :] = vrow
        b[:, 1] = gm
        for i in range(2, d + 1):
            M[:, i, i - 1] = 1.0
    m = st.error_line
    if m:
        M[:, d + 1, 0] = 1.0
        for i in range(2, m + 1):
            M[:, d + i, d + i - 1] = 1.0
    return M, b


def _phase_matrices(st, T, i, be, gm, gh, s):
    """Closed-loop matrices of phase ``i`` for arrays of tick gains (K,)."""
    N, nt, fl, n = st.sensor_ticks, st.n_tick, st.frame_line, st.n_states
    si = st.sensor_index
    K = gm.shape[0]
    M, b = _tick_blocks(st, T, be, gm, gh)
    if N == 1:  # fl = 0: the tick is the lifted step
        A = np.zeros((K, n, n))
        A[:, :nt, :nt] = M
        A[:, :nt, si] += b * s[:, None]
        return A
    ix, ie = n, n + 1
    na = n + 1 + (1 if fl else 0)
    Tk = np.zeros((K, na, na))
    Tk[:, :nt, :nt] = M
    Tk[:, :nt, ix] = b
    for r in range(nt, na):
        Tk[:, r, r] = 1.0
    A = Tk
    if i == 0:
        R0 = np.zeros((K, na, n))
        R0[:, :n, :n] = np.eye(n)
        R0[:, ix, si] = s
        if fl:
            R0[:, ie, 0] = 1.0
        A = A @ R0
    if i == N - 1:
        E = np.zeros((n, na))
        E[:nt, :nt] = np.eye(nt)
        if fl:
            E[nt, ie] = 1.0
            for ell in range(2, fl + 1):
                E[nt + ell - 1, nt + ell - 2] = 1.0
        A = E @ A
    return A


@dataclass(frozen=True)
class TickFamily:
    """Vertices of the periodic tick model over a box (:func:`tick_family`).

    Attributes
    ----------
    phases : tuple of numpy.ndarray
        ``phases[i]`` is ``(V_i, n_{i+1}, n_i)``: the vertex matrices of
        phase ``i`` (tick ``i`` of the sensor frame); every tick matrix of
        the family at that phase is a convex combination of them.
    names, lower, upper : tuple
        The physical box (as given).
    tick_parameters : tuple of tuple
        Per phase, ``(name, lo, hi)`` of the parameters the phase matrix is
        multi-affine in: the box parameters, and on the cone ``q_m`` (the
        fixture's ``sin(Delta + alpha) - sin(Delta)``) and ``kappa_h`` (the
        human's rotation factor) over their exact ranges.
    history : str
        How the cone's rotation factor is covered (empty for the path).
    exact : bool
        True when every vertex is a tick matrix of a parameter value (the
        path); False when independent ranges over-bound correlated terms
        (the cone's rotation terms).
    structure : symbolic.timing.Structure
        Timing counts.
    dt : float
        Servo period (s): the family is per tick.
    scalings : tuple of numpy.ndarray
        Per phase, the diagonal power-of-two scaling ``D_i`` of its state:
        :attr:`phases` hold ``D_{i+1}^{-1} A_i D_i`` (an exact similarity in
        floating point; a certificate ``P_i`` of the balanced family is
        ``D_i^{-1} P_i D_i^{-1}`` in plant coordinates).
    """

    phases: tuple
    names: tuple
    lower: tuple
    upper: tuple
    tick_parameters: tuple
    history: str
    exact: bool
    structure: object
    dt: float
    scalings: tuple = ()
    #: For the claim of :class:`analysis.lmi.RobustCertificate`.
    polynomial: bool = True
    remainder: float = 0.0
    scaling: np.ndarray | None = None

    @property
    def n_phases(self):
        """Number of phases ``N`` (servo ticks per sensor frame)."""
        return len(self.phases)

    def monodromy(self, index):
        """Frame map in plant coordinates: the product of the phase matrices
        taking vertex ``index[i]`` at phase ``i`` (an int takes the same
        vertex at every phase), unbalanced (``D_0 M D_0^{-1}``)."""
        idx = [index] * self.n_phases if isinstance(index, (int, np.integer)) \
            else list(index)
        out = self.phases[0][idx[0]]
        for i in range(1, self.n_phases):
            out = self.phases[i][idx[i]] @ out
        if self.scalings:
            sc = self.scalings[0]
            out = out * sc[:, None] / sc[None, :]
        return out


def _rotation_ok(task, user):
    from symbolic.plants import _moving_frame

    return _moving_frame(task, user)


def tick_family(task, user, *, k_d, box, **params):
    """Vertices of the periodic tick model over a box of tick-wise parameters.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    k_d : float
        Closed-loop gain of eq. (11), in [0, 1).
    box : dict
        ``name -> (lo, hi)`` for names in :data:`analysis.lmi.BOX_PARAMETERS`
        (SI units of the plant keywords); each may change at every tick.
    **params
        Other plant keywords (default :func:`models.params.paper_design`).

    Returns
    -------
    TickFamily

    Raises
    ------
    ValueError, TypeError
        As for :func:`analysis.lmi.plant_polytope`.
    """
    from symbolic import plant_arrays, structure_of
    from symbolic.plants import _as_task, _derivation

    from .lmi import _check_box, _design_keywords, bernstein_polytope

    box = _check_box(box, params)
    kw = _design_keywords(task, user, params)
    for name in box:
        kw.pop(name, None)
    # validate the design at the two extreme corners (the plant's checks)
    plant_arrays(task, user, k_d=k_d, **kw,
                 **{n: np.array([box[n][0], box[n][1]]) for n in box})
    T = float(kw["servo_period"])
    st = structure_of(servo_period=T, servo_delay=kw.get("servo_delay", 0.0),
                      sensor_period=kw.get("sensor_period"),
                      sensor_latency=kw.get("sensor_latency", 0.0),
                      human_delay=kw.get("human_delay", 0.0))
    human = user == "human"
    rotates = _rotation_ok(task, user)
    if isinstance(task, str) and task in ("rcm", "path"):
        # the shipped (or cached) code of symbolic.derive.numeric_coefficients,
        # bitwise the same function (tests/test_cache.py), without sympy
        coef = _derivation(task, user).coefficients
    else:  # a fixture: its generic derivation
        task = _as_task(task)
        if rotates:
            raise ValueError(
                f"task='fixture {task.name}' ({task!r}): time_variation='tick' bounds "
                "the rotation factor over every force history in closed form for the "
                "paper's cone only, and this fixture's reference moves (its error frame "
                "turns); allowed: time_variation='frame' (its assumption is stated), or a "
                "fixture at rest or straight")
        coef = _derivation(task, user).coefficients
    d, N, L = st.servo_delay_ticks, st.sensor_ticks, st.latency_frames

    def rng(name):
        return box[name] if name in box else (float(kw[name]), float(kw[name]))

    names_phys = [n for n in ("c", "c_tau", "force", "human_gain", "error_scale")
                  if n in box]

    def physical(theta, names):
        # a box parameter that the phase does not take directly (the cone's
        # force, replaced by q_m) only enters ratios independent of it
        vals = {n: np.full(theta.shape[0], float(kw[n]) if n in kw else
                           0.5 * (box[n][0] + box[n][1]))
                for n in ("c", "c_tau", "force", "human_gain", "error_scale")}
        for j, n in enumerate(names):
            if n in vals:
                vals[n] = theta[:, j]
        return vals

    phases, tick_params = [], []
    history = ""
    if rotates:
        c_lo, c_hi = rng("c")
        f_lo, f_hi = rng("force")
        a_lo, a_hi = c_lo * f_lo * T, c_hi * f_hi * T
        # beta_m is proportional to c F (checked at two points)
        b1 = float(coef(1.0, 0.0, k_d, 1.0, 1.0, 0.0)[1])
        b2 = float(coef(2.5, 0.0, k_d, 0.3, 1.0, 0.0)[1])
        if not abs(b2 - 0.75 * b1) <= 1e-12 * abs(b1):
            raise RuntimeError("beta_m is not proportional to c F: the rotation "
                               "bound of analysis.tickwise does not apply")
        history = (
            f"rotation factor over every force history: turn per tick alpha = c F T "
            f"in [{a_lo:.4g}, {a_hi:.4g}] rad, the turn from each sample to the "
            f"application of its command any value in [A alpha_lo, A alpha_hi] "
            f"(A = d + L N + i ticks)")
    for i in range(N):
        names = list(names_phys)
        lo = [box[n][0] for n in names]
        hi = [box[n][1] for n in names]
        if rotates:
            A_m = d + L * N + i
            if a_lo == a_hi:
                # a point (neither c nor F in the box): the factors at the
                # design as computed, as every other model; their relative
                # rounding is checked at the box's corners
                # (analysis.lmi.box._rotation_note, <= 16 n eps)
                q_lo, q_hi = sin_difference_range(A_m * a_lo, A_m * a_hi, a_lo, a_hi)
                kr = mean_cos_range(d * a_lo, d * a_hi, a_lo, a_hi) if human else None
            else:  # the exact ranges enclosed despite their rounding (audit9)
                (q_lo, q_hi), _ = _widened_ranges(A_m * a_lo, A_m * a_hi, a_lo, a_hi)
                kr = _widened_ranges(d * a_lo, d * a_hi, a_lo, a_hi)[1] if human else None
            names = [n for n in names if n not in ("force",)] + ["q_m"]
            lo = [box[n][0] for n in names[:-1]] + [q_lo]
            hi = [box[n][1] for n in names[:-1]] + [q_hi]
            if human:
                k_lo, k_hi = kr
                names.append("kappa_h")
                lo.append(k_lo)
                hi.append(k_hi)

        def fun(theta, names=tuple(names), i=i):
            theta = np.asarray(theta, dtype=float)
            v = physical(theta, names)
            be, bm, bh = (np.broadcast_to(np.asarray(x, dtype=float),
                                          (theta.shape[0],)).copy()
                          for x in coef(v["c"], v["c_tau"], k_d, v["force"],
                                        v["error_scale"], v["human_gain"]))
            gh = bh * v["human_gain"] if human else np.zeros(theta.shape[0])
            if rotates:
                q = theta[:, names.index("q_m")]
                # beta_m kappa = (beta_m / (c F)) q / T
                gm = bm / (v["c"] * v["force"]) * q / T
                if human:
                    gh = gh * theta[:, names.index("kappa_h")]
            else:
                gm = bm
            if np.any(be != 0):
                raise RuntimeError("beta_e is not zero: tick model contract broken")
            return _phase_matrices(st, T, i, 0.0, gm, gh, v["error_scale"])

        if names:
            r, c = fun(np.array([[0.5 * (a + b) for a, b in zip(lo, hi)]])).shape[1:]
            n_sq = max(r, c)

            def square(theta, fun=fun, r=r, c=c, n_sq=n_sq):
                out = np.zeros((np.shape(theta)[0], n_sq, n_sq))
                out[:, :r, :c] = fun(theta)
                return out

            poly = bernstein_polytope(square, names, lo, hi, max_degree=2, rtol=_FIT_RTOL)
            if not poly.polynomial:  # multi-affine by construction: rounding only
                rngs = ", ".join(f"{n} in [{a:.17g}, {b:.17g}]"
                                 for n, a, b in zip(names, lo, hi))
                from .lmi.bernstein import NotApproximated

                raise NotApproximated(
                    f"time_variation='tick': phase {i}'s matrices are not multi-affine to "
                    f"rounding in {rngs} at k_d={k_d!r} (Bernstein fit error "
                    f"{poly.fit_error:.3g} against the rounding level "
                    f"{_FIT_RTOL:g} of their norm): the box's effect on them is "
                    f"within their rounding; allowed: a box each of whose ranges "
                    f"changes the matrices by more than their rounding, or a point design")
            verts = poly.vertices[:, :r, :c]
        else:
            verts = fun(np.zeros((1, 0)))
        phases.append(np.ascontiguousarray(verts))
        tick_params.append(tuple((n, float(a), float(b)) for n, a, b in zip(names, lo, hi)))
    # balance: the lifted state's power-of-two scaling D (at the box centre,
    # as analysis.lmi.plant_polytope), x_h scaled like s x[sensor], e_0 like
    # e; each phase becomes D_{i+1}^{-1} A_i D_i, an exact similarity chain
    from scipy.linalg import matrix_balance

    centre = plant_arrays(task, user, k_d=k_d, **kw,
                          **{n: 0.5 * (box[n][0] + box[n][1]) for n in box}).A
    _, (sc, _) = matrix_balance(np.abs(centre), permute=False, separate=True)
    sc = np.clip(np.asarray(sc, dtype=float), 2.0 ** -30, 2.0 ** 30)
    s_mid = 0.5 * sum(rng("error_scale"))
    extra = [sc[st.sensor_index] * 2.0 ** round(math.log2(s_mid))]
    if st.frame_line:
        extra.append(sc[0])
    sizes = [p.shape[2] for p in phases]
    scal = [sc if m == sc.size else np.concatenate([sc, extra])[:m] for m in sizes]
    phases = [p * scal[i][None, None, :] / scal[(i + 1) % N][None, :, None]
              for i, p in enumerate(phases)]
    return TickFamily(
        phases=tuple(phases), names=tuple(box), scalings=tuple(scal),
        lower=tuple(box[n][0] for n in box), upper=tuple(box[n][1] for n in box),
        tick_parameters=tuple(tick_params), history=history,
        # the cone is over-bounded only when the turns vary (c or F in the box)
        exact=not rotates or a_lo == a_hi, structure=st, dt=T,
    )
