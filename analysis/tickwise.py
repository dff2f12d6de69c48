r"""Certificates for parameters that change at every servo tick.

The user's force is sampled at every servo tick, and the gains it sets
change with it; the lifted frame model of :func:`analysis.lmi.plant_polytope`
(one matrix per sensor frame) can only hold them constant over a frame.
This module certifies the loop for parameters that vary *arbitrarily from
tick to tick* inside a box, and, on the cone, for the rotation factor that
the force's *history* sets.

The periodic tick model
-----------------------
With ``N`` servo ticks per sensor frame the tick dynamics are periodic in
the tick index ``i = k mod N``.  The state at a frame start is the lifted
state ``x`` of :func:`symbolic.plant_arrays` (``n`` states: the tick states
``z`` and the frame-sample register ``w``); inside a frame it is augmented
by the held measurement ``x_h = s x[sensor]`` and, when there is a frame
register, the error ``e_0`` at the frame start (``n + 1`` or ``n + 2``
states).  Phase ``i`` maps the phase-``i`` state to the phase-``i + 1``
state:

* ``i = 0`` loads ``x_h`` and ``e_0``, then runs a tick;
* every tick runs ``z -> M(theta_k) z + b(theta_k) x_h``, the tick blocks of
  :func:`symbolic.plant_arrays` with the parameters ``theta_k`` of that
  tick (:func:`_tick_blocks`);
* ``i = N - 1`` also shifts ``e_0`` into the frame register and drops
  ``x_h``, ``e_0``.

The product of the ``N`` phase matrices at constant parameters is the
lifted matrix (tested to rounding).  Each phase matrix depends only on the
parameters of its own tick and is multi-affine in them, so the images of
the box corners, one set per phase, contain every tick matrix of the box
(:func:`analysis.lmi.bernstein_polytope` confirms the degrees numerically).

The cone's rotation factor under a time-varying force
-----------------------------------------------------
A command formed at tick ``k`` from a sample ``A`` ticks old acts in the
tick ``k + d`` and is turned by the rotating error frame
(:func:`symbolic.derive.rotating_frame`): its per-tick gain carries
``kappa = (sin(Delta + alpha_k) - sin(Delta)) / alpha_k``, with
``alpha_k = c F_k T`` the turn during its own application tick and
``Delta`` the turn from the sample to the start of that tick, the sum of
``alpha_j`` over the ``A`` commands applied in between (formed at ticks
``k - d - ...``, all before ``k``).  At a constant force ``Delta = A alpha``
gives the lifted model's ``kappa(A)``; under a varying force ``Delta`` is
any value in ``[A alpha_lo, A alpha_hi]``, independently of ``alpha_k``.
The fixture's per-tick gain is ``beta_m kappa = (beta_m / (c F)) q / T`` with
``q = sin(Delta + alpha) - sin(Delta)`` (``beta_m`` is proportional to
``c F``, checked), and the human's ``h kappa_h`` with
``kappa_h = q_h / alpha`` over its own turn ``Delta_h`` in ``[d alpha_lo,
d alpha_hi]``.  The model therefore takes ``q`` (fixture) and ``kappa_h``
(human) as tick parameters over their *exact* ranges on the rectangle of
``(Delta, alpha)`` (:func:`sin_difference_range`, :func:`mean_cos_range`):
every force history in the box gives tick matrices inside the family.
Treating ``q``, ``kappa_h``, ``c``, ``c_tau`` and ``K_h`` as independent is
the only over-bound (``exact`` is False for the cone).

The LMIs
--------
``"common"``: one ``P_i`` per phase with ``A' P_{i+1} A - P_i <= -delta I``
for every vertex ``A`` of phase ``i`` (a periodic quadratic Lyapunov
function); ``"poly"``: one ``P_{i,v}`` per phase and vertex with
``A_{i,v}' P_{i+1,w} A_{i,v} - P_{i,v} <= -delta I`` for all ``v, w``
(Daafouz-Bernussou, periodic).  Either way ``V_k = x_k' P x_k`` decreases
at every tick for every sequence of tick parameters in the family, which
proves asymptotic stability of the linearised loop for arbitrary tick-wise
variation.  The strictness is measured at unit total trace with the
explicit margin of :mod:`analysis.lmi`, the normalisations are tried in the
same order, and a point is only accepted after the numpy check of
:func:`check_periodic`: every ``P`` positive definite and every difference
negative definite beyond the rounding allowance of
:func:`analysis.lmi.check_lyapunov`.

Cost
----
The SDP has one ``P`` per tick of the frame (``N`` times the variables of
the lifted model) and ``N`` times its LMIs.  Small models solve in well
under a second (the path with the perfect user, ``N = 10``, 3 and 5
states; the cone, ``N = 1``).  For the operator's 47-state delay line
(path/human, ``N = 10``) one solve did not finish in 17 minutes on the
2-core development machine under load 7-13, against 40 s for the lifted
model: ``time_variation="frame"`` in :func:`analysis.lmi.certify_box` is the
quick answer there, and its result states the assumption it adds.

Examples
--------
>>> fam = tick_family("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)})
>>> fam.n_phases, [v.shape for v in fam.phases[:2]]
(10, [(2, 5, 3), (2, 5, 5)])
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TickFamily",
    "tick_family",
    "sin_difference_range",
    "mean_cos_range",
    "PeriodicCheck",
    "check_periodic",
    "periodic_lyapunov",
    "MAX_SDP_VARIABLES",
]

_EPS = np.finfo(float).eps
_FP_FACTOR = 64.0


# --------------------------------------------------------------------------
# exact ranges of the rotation terms over a rectangle of turns
# --------------------------------------------------------------------------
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
        ``(min q, max q)``.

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


# --------------------------------------------------------------------------
# the periodic tick model
# --------------------------------------------------------------------------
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
    from symbolic.derive import numeric_coefficients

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
        coef = numeric_coefficients(task, user)
    else:  # a fixture: its generic derivation
        from symbolic.plants import _as_task, _derivation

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
            q_lo, q_hi = sin_difference_range(A_m * a_lo, A_m * a_hi, a_lo, a_hi)
            names = [n for n in names if n not in ("force",)] + ["q_m"]
            lo = [box[n][0] for n in names[:-1]] + [q_lo]
            hi = [box[n][1] for n in names[:-1]] + [q_hi]
            if human:
                k_lo, k_hi = mean_cos_range(d * a_lo, d * a_hi, a_lo, a_hi)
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

            poly = bernstein_polytope(square, names, lo, hi, max_degree=2, rtol=1e-9)
            if not poly.polynomial:
                raise RuntimeError(  # pragma: no cover - multi-affine by construction
                    f"phase {i} is not polynomial in {names}")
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


# --------------------------------------------------------------------------
# periodic Lyapunov functions
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class PeriodicCheck:
    """Numpy check of a periodic Lyapunov certificate (:func:`check_periodic`).

    Attributes
    ----------
    ok : bool
        Every ``P`` positive definite and every Lyapunov difference negative
        definite, beyond the floating-point allowance.
    min_eig_p : float
        Smallest eigenvalue of the ``P`` over the largest.
    max_eig_lyapunov : float
        Largest eigenvalue of the differences over the largest ``P``
        eigenvalue (< 0 for a certificate).
    contraction : float
        ``max ||R_to A R_from^{-1}||_2`` (``P = R' R``): the per-tick factor
        by which ``sqrt(x' P x)`` shrinks at least, for every tick sequence
        of the family.
    allowance : float
        Largest rounding allowance used, relative to ``max ||P||``.
    """

    ok: bool
    min_eig_p: float
    max_eig_lyapunov: float
    contraction: float
    allowance: float


def _transitions(family_phases, formulation):
    """``(A, from, to)`` with P indices: phase (common) or (phase, vertex)."""
    N = len(family_phases)
    out = []
    for i, verts in enumerate(family_phases):
        nxt = (i + 1) % N
        for v, A in enumerate(verts):
            if formulation == "common":
                out.append((A, i, nxt))
            else:
                for w in range(family_phases[nxt].shape[0]):
                    out.append((A, (i, v), (nxt, w)))
    return out


def _p_keys(family_phases, formulation):
    if formulation == "common":
        return [(i, verts.shape[2]) for i, verts in enumerate(family_phases)]
    return [((i, v), verts.shape[2]) for i, verts in enumerate(family_phases)
            for v in range(verts.shape[0])]


def check_periodic(phases, P):
    """Check a periodic Lyapunov certificate with numpy.

    Parameters
    ----------
    phases : sequence of (V_i, n_{i+1}, n_i) arrays
        Vertex matrices per phase (:attr:`TickFamily.phases`).
    P : dict
        ``phase -> (n_i, n_i)`` (common) or ``(phase, vertex) -> (n_i, n_i)``
        (poly); symmetrised before the check.

    Returns
    -------
    PeriodicCheck
    """
    formulation = "common" if all(isinstance(k, (int, np.integer)) for k in P) else "poly"
    Ps = {k: 0.5 * (np.asarray(v, float) + np.asarray(v, float).T) for k, v in P.items()}
    if not all(np.all(np.isfinite(v)) for v in Ps.values()):
        return PeriodicCheck(False, math.nan, math.nan, math.nan, math.nan)
    eig = {k: np.linalg.eigvalsh(v) for k, v in Ps.items()}
    norm = {k: float(np.max(np.abs(e))) for k, e in eig.items()}
    scale = max(norm.values())
    if scale == 0.0:
        return PeriodicCheck(False, 0.0, math.nan, math.nan, math.nan)
    ok = True
    for k, e in eig.items():
        n = e.size
        ok = ok and bool(e[0] > _FP_FACTOR * n * _EPS * norm[k])
    worst, allowance, contraction = -math.inf, 0.0, -math.inf
    chol = {}
    pos = all(e[0] > 0 for e in eig.values())
    if pos:
        try:
            chol = {k: np.linalg.cholesky(v).T for k, v in Ps.items()}  # P = R' R
        except np.linalg.LinAlgError:
            pos = False
    for A, a, b in _transitions([np.asarray(p) for p in phases], formulation):
        M = A.T @ Ps[b] @ A - Ps[a]
        M = 0.5 * (M + M.T)
        lam = float(np.linalg.eigvalsh(M)[-1])
        n = max(A.shape)
        slack = _FP_FACTOR * n * _EPS * (np.linalg.norm(A, 2) ** 2 * norm[b] + norm[a])
        ok = ok and lam < -slack
        worst = max(worst, lam / scale)
        allowance = max(allowance, slack / scale)
        if pos:
            contraction = max(contraction, float(np.linalg.norm(
                chol[b] @ A @ np.linalg.inv(chol[a]), 2)))
    if not pos:
        contraction = math.nan
    ok = bool(ok and pos and contraction < 1.0)
    return PeriodicCheck(ok, float(min(e[0] for e in eig.values()) / scale),
                         float(worst), float(contraction), float(allowance))


#: Largest number of scalar SDP variables :func:`periodic_lyapunov` accepts by
#: default.  Measured with Clarabel (path/human, N = 10, one box parameter,
#: load 8-10 on 2 cores): 897 variables 7.5 s, 2 737 22 s, 4 032 67 s,
#: 5 577 107 s; the 47-state operator delay line needs 11 712 and did not
#: finish in 17 min.
MAX_SDP_VARIABLES = 6000


def periodic_lyapunov(phases, *, formulation="common", solver="CLARABEL",
                      margin=1e-7, solver_options=None,
                      max_variables=MAX_SDP_VARIABLES):
    """Periodic (poly-)quadratic Lyapunov function of a tick family (SDP).

    Parameters
    ----------
    phases : sequence of (V_i, n_{i+1}, n_i) arrays
        Vertex matrices per phase.
    formulation : {"common", "poly"}
        One ``P`` per phase, or one per phase and vertex (module docstring).
    solver, margin, solver_options
        As for :func:`analysis.lmi.common_lyapunov`.
    max_variables : int or None, optional
        Refuse (ValueError) an SDP with more scalar variables than this
        (default :data:`MAX_SDP_VARIABLES`; None: no limit).  The solve time
        grows about as the cube of the variable count.

    Returns
    -------
    analysis.lmi.LyapunovCertificate
        ``P`` a dict (see :func:`check_periodic`), ``check`` a
        :class:`PeriodicCheck`; ``vertex_spectral_radius`` the largest
        spectral radius of the frame products that take the same vertex at
        every phase (constant parameters; nan when the phases have different
        numbers of vertices, e.g. a parameter that enters one phase only).

    Examples
    --------
    Two phases of a scalar loop: ``0.5`` then ``1.5`` is stable over a
    period (0.75), though one phase expands:

    >>> import numpy as np
    >>> cert = periodic_lyapunov([np.array([[[0.5]]]), np.array([[[1.5]]])])
    >>> cert.status, cert.check.contraction < 1
    ('certified', True)
    """
    from .lmi import (LyapunovCertificate, _NORMALISATIONS, _check_margin,
                      _check_solver, _import_cvxpy)

    phases = [np.asarray(p, dtype=float) for p in phases]
    N = len(phases)
    if N == 0:
        raise ValueError("phases must hold at least one phase")
    for i, p in enumerate(phases):
        nxt = phases[(i + 1) % N]
        if p.ndim != 3 or p.shape[0] == 0 or p.shape[1] != nxt.shape[2]:
            raise ValueError(
                f"phase {i} has shape {p.shape}; expected (V, n_next, n) with n_next "
                f"the state size of phase {(i + 1) % N} ({nxt.shape[2]})")
        if not np.all(np.isfinite(p)):
            raise ValueError(f"phase {i} contains NaN or inf")
    if formulation not in ("common", "poly"):
        raise ValueError(f"formulation={formulation!r} is not one of ('common', 'poly')")
    margin = _check_margin(margin)
    n_var = sum(n * (n + 1) // 2 for _, n in _p_keys(phases, formulation))
    if max_variables is not None and n_var > max_variables:
        sizes = sorted({p.shape[2] for p in phases})
        raise ValueError(
            f"time_variation='tick' needs {n_var} SDP variables ({len(phases)} "
            f"phases of {'/'.join(map(str, sizes))} states, formulation "
            f"{formulation!r}), above max_variables={max_variables} (allowed: "
            f"<= {max_variables}; the solve time grows as its cube). Use "
            f"time_variation='frame' (its result states the frame-wise "
            f"assumption), a shorter delay, or periodic_lyapunov(..., "
            f"max_variables=None)")
    V = sum(p.shape[0] for p in phases)
    # constant parameters: the same vertex at every phase (corner images of
    # one box share their index across phases)
    rho = math.nan  # not defined when the phases have different vertex counts
    if all(p.shape[0] == phases[0].shape[0] for p in phases):
        rho = 0.0
        for v in range(phases[0].shape[0]):
            M = phases[0][v]
            for i in range(1, N):
                M = phases[i][v] @ M
            rho = max(rho, float(np.max(np.abs(np.linalg.eigvals(M)))))

    def result(status, solver_name, solver_status, P=None, check=None):
        return LyapunovCertificate(
            status=status, formulation=formulation, P=P, check=check,
            solver=solver_name, solver_status=solver_status, margin=margin,
            n_vertices=V, vertex_spectral_radius=rho)

    if rho >= 1.0:
        return result("infeasible", "none",
                      f"frame product at constant parameters has spectral radius "
                      f"{rho:.6g} >= 1")
    cp = _import_cvxpy()
    solver = _check_solver(solver, cp)
    options = {} if solver_options is None else dict(solver_options)
    trans = _transitions(phases, formulation)
    tried, estimates = [], []
    res = None
    for normalisation in _NORMALISATIONS + ("feasibility",):
        if normalisation == "feasibility":
            delta0 = 0.5 * max(estimates, default=0.0)
            if not delta0 > margin:
                break
        else:
            delta0 = None
        res, retry, Pval = _solve_periodic(cp, phases, formulation, normalisation,
                                           solver, margin, options, delta0, result)
        tried.append(f"{normalisation}: {res.solver_status}")
        if not retry:
            break
        if Pval is not None:
            estimates.append(_strictness(trans, Pval))
    if len(tried) > 1:
        res = LyapunovCertificate(**{**res.__dict__, "solver_status": " | ".join(tried)})
    return res


def _strictness(trans, P):
    tr = sum(float(np.trace(v)) for v in P.values())
    if not tr > 0:
        return -math.inf
    worst = max(float(np.linalg.eigvalsh(0.5 * (M + M.T))[-1]) for M in (
        A.T @ P[b] @ A - P[a] for A, a, b in trans))
    return -worst / tr


def _solve_periodic(cp, phases, formulation, normalisation, solver, margin,
                    options, delta0, result):
    """One SDP solve: ``(LyapunovCertificate, retry, P or None)``."""
    keys = _p_keys(phases, formulation)
    trans = _transitions(phases, formulation)
    Ps = {k: cp.Variable((n, n), symmetric=True) for k, n in keys}
    trace = sum(cp.trace(P) for P in Ps.values())
    if normalisation == "trace":
        delta, constraints, objective = 1.0, [], cp.Minimize(trace)
    elif normalisation == "strictness":
        delta = cp.Variable()
        constraints, objective = [trace == 1.0], cp.Maximize(delta)
    else:
        delta = float(delta0)
        constraints, objective = [trace == 1.0], cp.Minimize(0.0)
    for A, a, b in trans:
        M = A.T @ Ps[b] @ A - Ps[a]
        constraints.append(0.5 * (M + M.T) << -delta * np.eye(A.shape[1]))
    problem = cp.Problem(objective, constraints)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate",
                                    category=UserWarning)
            problem.solve(solver=solver, **options)
    except cp.SolverError as exc:
        return result("unverified", solver, f"SolverError: {exc}"), True, None
    status = str(problem.status)
    if status == cp.INFEASIBLE:
        return result("infeasible", solver, status), False, None
    if any(P.value is None for P in Ps.values()):
        return result("unverified", solver, status), True, None
    Pval = {k: 0.5 * (np.asarray(P.value, float) + np.asarray(P.value, float).T)
            for k, P in Ps.items()}
    check = check_periodic(phases, Pval)
    if status != cp.OPTIMAL:
        return result("unverified", solver, status, Pval, check), True, Pval
    tr = sum(float(np.trace(v)) for v in Pval.values())
    strict = (1.0 / tr if normalisation == "trace" else
              float(delta.value) if normalisation == "strictness" else delta)
    if not (tr > 0 and strict > margin):
        return result("infeasible", solver, f"{status}; strictness {strict:.3g} <= "
                      f"margin {margin:.3g}", Pval, check), False, Pval
    if not check.ok:
        return result("unverified", solver, f"{status}; numpy check failed",
                      Pval, check), False, Pval
    return result("certified", solver, status, Pval, check), False, Pval
