r"""Linearised fixture plants: vectorised matrices and python-control systems.

The matrices are assembled in numpy from the coefficients of the sympy
linearisation (:func:`symbolic.derive.linearise`, lambdified with
``cse=True``; kept on disk by :mod:`symbolic.cache`), with the
shift-register structure of
:func:`symbolic.derive.tick_model` (tested equal to it for small delays).

The canonical model (see :mod:`symbolic.timing` for the state layout)
---------------------------------------------------------------------
Per servo tick ``k`` (period ``T``), with ``x`` the fixture's error input
(measured units), held over a sensor frame of ``N`` ticks:

.. math::

    v[k] = \kappa_m(i)\, \beta_m x - \kappa_h \beta_h K_h e[k - d_h],
    \qquad e[k+1] = e[k] + T v[k - d],

at tick ``i`` of the frame, where ``beta_m = -a/s``,
``a = c (1 - c_tau) F s k_d / (1 - k_d)`` (the fixture loop gain, 1/s) and
``beta_h K_h = h = c c_tau K_h`` (the human loop gain, 1/s) come out of the
derivation.  The held measured error is ``e_m = s e[(j - L) N]`` during
frame ``j``.  ``kappa_m(i) = kappa(d + L N + i)`` and ``kappa_h = kappa(d)``
are the factors of the cone's rotating error frame
(:func:`rotation_factors`, derived in
:func:`symbolic.derive.rotating_frame`: the correction commanded from a
sample acts when the tool has turned on about the cone axis); both are 1
for the straight path.  With ``N > 1`` the model is lifted to the frame
rate: over a frame the ticks ``z -> M z + kappa_m(i) b x`` give
``z -> M^N z + (sum_{i<N} kappa_m(i) M^(N-1-i) b) x`` (for the path, with
all factors 1, computed as the ``N``-th power of the augmented matrix
``[[M, b], [0, 1]]``; for the cone by Horner's rule over the ticks).  The
closed loop stays affine and of rank one in ``g = k_d / (1 - k_d)``: the
factors depend on ``c, F, T`` and the timing only.

Inputs, outputs and signs
-------------------------
``kind="loop"`` (:func:`fixture_loop`)
    Input: the fixture's error input ``x`` (error units).  Output:
    ``-e_m``.  Its transfer function ``L(z)`` has positive DC sign (an
    integrator ``T a / (z - 1)`` at low frequency for the perfect user);
    the human loop stays closed inside it.
``kind="closed"`` (:func:`closed_loop`)
    Input: a reference offset ``r`` (error units): the fixture sees
    ``x = e_m - r``, i.e. ``-r`` is an additive signal at its error input.
    Output: the measured error ``e_m``.  With this sign
    ``closed_loop == control.feedback(fixture_loop, 1)`` in poles *and*
    transfer function: the same ``A`` and ``D = 0``, with ``B`` and ``C``
    both negated (feedback's output is ``-e_m``, its input ``r``); its DC
    gain is ``a / (a + h)`` (1 for the perfect user).

Modules
-------
This module is the public face and holds the characteristic polynomial
(:func:`characteristic_coefficients` and its closed forms); the inputs'
checks and the derivation's coefficients are in :mod:`symbolic.plant_inputs`,
the numpy arrays (:func:`plant_arrays`, :class:`PlantArrays`) in
:mod:`symbolic.plant_matrices`, the python-control systems in
:mod:`symbolic.plant_systems`, the lifted human loop's closed form and its
rounding bound in :mod:`symbolic.plant_lifted`.  Every name is importable
from here as before.
"""

from __future__ import annotations

import numpy as np

from .plant_inputs import (  # noqa: F401  (re-exported: analysis, symbolic, tests)
    _KINDS,
    _TASKS,
    _USERS,
    _arm_terms,
    _as_task,
    _check_param,
    _check_task_user,
    _coefficients,
    _derivation,
    _family,
    _label,
    _moving_frame,
    _rotation,
    _rotation_error,
    _GAIN_REL,
    _validate,
)
from .plant_lifted import (  # noqa: F401  (re-exported; called here as plants._lifted_coefficients)
    _compact,
    _lifted_coefficients,
    _lifted_tables,
    _merged_tables,
)
from .plant_matrices import (  # noqa: F401  (re-exported)
    ENTRY_MAX,
    PlantArrays,
    _assemble,
    _check_magnitude,
    _largest,
    _tick_model,
    loop_gains,
    plant_arrays,
    rotation_factors,
)
from .plant_systems import _statespace, closed_loop, fixture_loop  # noqa: F401
from .timing import structure_of

__all__ = [
    "PlantArrays",
    "plant_arrays",
    "closed_loop",
    "fixture_loop",
    "loop_gains",
    "rotation_factors",
    "characteristic_coefficients",
    "structure_of",
    "ENTRY_MAX",
]


# --------------------------------------------------------------------------
# characteristic polynomial
# --------------------------------------------------------------------------
def _poly_from_roots(roots):
    """Monic coefficients (highest first) from stacked roots (..., n)."""
    n = roots.shape[-1]
    coef = np.zeros(roots.shape[:-1] + (n + 1,), dtype=complex)
    coef[..., 0] = 1.0
    for i in range(n):
        coef[..., 1:i + 2] = (coef[..., 1:i + 2]
                              - roots[..., i, None] * coef[..., :i + 1])
    return coef.real


def _poly_by_interpolation(A):
    """Coefficients of det(z I - A) from its values at n + 1 roots of unity.

    ``p(w_k) = det(w_k I - A)`` (batched LU) at ``w_k = exp(2 pi i k/(n+1))``
    and an inverse DFT; exact in exact arithmetic and independent of the
    eigenvalue solver.  Loops over the ``n + 1`` nodes, not over points.
    """
    n = A.shape[-1]
    K = n + 1
    w = np.exp(2j * np.pi * np.arange(K) / K)
    eye = np.eye(n)
    vals = np.empty(A.shape[:-2] + (K,), dtype=complex)
    for k in range(K):
        vals[..., k] = np.linalg.det(w[k] * eye - A)
    c = np.fft.fft(vals, axis=-1).real / K  # ascending powers
    c = c[..., ::-1].copy()
    c[..., 0] = 1.0  # monic (exact)
    return c


def _structure_from(task, user, p, shape, st, T, arm, bound=False, narrow=False):
    """The ``method="structure"`` closed forms of :func:`characteristic_coefficients`.

    Returns ``(coef, relerr)``: ``relerr`` the per-coefficient bound on the
    relative rounding error of the lifted human loop
    (:func:`_lifted_coefficients`), None for the other closed forms (at most
    two terms per coefficient) unless ``bound``: then their bound too,
    ``(terms + 4) eps`` times the sum of the terms' magnitudes over the
    coefficient (the products ``T a kappa``, ``T h kappa`` as computed),
    plus each term's error from its inputs (the gains' ``8 eps`` and the
    rotation factors' absolute bound, :func:`_rotation_error`: a cone turning
    fast per tick has ``kappa`` near zero with no relative bound, audit6);
    ``bound="abs"`` (dense only): that bound as an absolute error.
    With ``narrow``: ``((cols, values, n + 1), relerr)``, only the columns
    that have a term (ascending; every other coefficient is an exact 0),
    ``values`` and ``relerr`` of shape ``shape + (cols.size,)``, the dense
    result's values bitwise; with ``narrow`` and ``bound="max"`` (the short
    forms) ``relerr`` is only the largest bound over cells and columns (a
    0-d array: a column of one term needs no per-cell work).
    """
    _, bm, bh = _coefficients(task, user, p, shape)
    Ta = -T * p["error_scale"] * bm
    # the human's term: only the human loop has one (a perfect-user grid's
    # 40 000-cell product was computed and never read)
    Th = (T * _compact(np.broadcast_to(p["human_gain"], shape)) * _compact(bh)
          if user == "human" else None)
    d, N, L, dh = (st.servo_delay_ticks, st.sensor_ticks,
                   st.latency_frames, st.human_delay_ticks)
    km, kh = _rotation(task, user, p, shape, st, T)
    # the inputs' own rounding (the gains' and the rotation factors', audit6):
    # each term's absolute error from them, added to the bound of its sum
    dkm, dkh = _rotation_error(task, p, shape, st, T, km, kh) if bound else (None, None)
    if km is None:  # the path: all factors 1 (broadcast, not per cell)
        km = np.ones(N)
    if kh is None:
        kh = np.ones(())
    eps = np.finfo(float).eps

    def inexact(base, kappa, dkappa, kind="Ta"):
        """The error of the term ``base kappa`` from its inputs, lazily:
        ``(kind, base, kappa, dkappa)`` (:func:`_input_abs`, :func:`_input_rel`)."""
        return (kind, base, kappa, dkappa)

    n = st.n_states
    extra = [0]  # terms every coefficient's bound counts besides its own
    if narrow:  # the columns with a term, as the dense code adds them
        terms = {0: [1.0]}  # the monic 1 (broadcast: no per-cell array of ones)
        errs = {}

        def add(col, term, err=None):
            terms.setdefault(col, []).append(term)
            if err is not None:
                errs.setdefault(col, []).append(err)

        def result():
            cols = np.array(sorted(terms), dtype=np.int64)
            # (columns,) + shape, seen as shape + (columns,): columns contiguous
            vals = np.zeros((cols.size,) + shape)
            if bound == "max":
                return (cols, np.moveaxis(vals, 0, -1), n + 1), _max_bound(terms, cols, vals)
            mag = np.zeros((cols.size,) + shape) if bound else None
            cnt = np.zeros(cols.size)
            for i, col in enumerate(cols):
                for k, term in enumerate(terms[col]):
                    vals[i] += term
                    if bound and not (col == 0 and k == 0):
                        mag[i] += np.abs(term)
                        cnt[i] += 1
            if not bound:
                return (cols, np.moveaxis(vals, 0, -1), n + 1), None
            mag[0] = 1.0
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = ((cnt + extra[0] + 4) * eps).reshape(
                    (-1,) + (1,) * len(shape)) * mag
                for i, col in enumerate(cols):
                    for e in errs.get(col, ()):
                        rel[i] = rel[i] + _input_abs(e)
                rel = rel / np.abs(vals)
            rel[(vals == 0) & (mag == 0)] = 0.0
            return (cols, np.moveaxis(vals, 0, -1), n + 1), np.moveaxis(rel, 0, -1)

        def _max_bound(terms, cols, vals):
            # vals filled as above; the largest bound over cells and columns
            # (the same formula): a column of one term is that term exactly
            # (0 + t), so its summation bound is (1 + extra + 4) eps wherever
            # t != 0; only a column of two or more terms can cancel, and a
            # column whose inputs' error is not relative to it (a rotation
            # factor near zero) is taken on its own
            worst = (extra[0] + 5) * eps
            for i, col in enumerate(cols):
                tl = terms[col] if col != 0 else terms[col][1:]
                for term in terms[col]:
                    vals[i] += term
                if len(tl) < 2:
                    if col != 0 and col in errs:  # one term: its relative error
                        worst = float(np.maximum(worst, (extra[0] + 5) * eps
                                                 + _input_rel(errs[col][0])))
                    continue
                mag = np.abs(tl[0])
                for term in tl[1:]:
                    mag = mag + np.abs(term)
                if col == 0:
                    mag = mag + 1.0
                num = (len(tl) + extra[0] + 4) * eps * mag
                for e in errs.get(col, ()):
                    num = num + _input_abs(e)
                with np.errstate(divide="ignore", invalid="ignore"):
                    r = num / np.abs(vals[i])
                r = np.where((vals[i] == 0) & (num == 0), 0.0, r)
                # np.maximum: a nan (a non-finite term) stays nan, as rel.max() does
                worst = float(np.maximum(worst, np.max(r)))
            # times 1 + 4 eps: at least the per-cell formula's value however its
            # roundings fall (the same formula in another order)
            return np.asarray(worst * (1.0 + 4.0 * eps))
    else:
        coef = np.zeros(shape + (n + 1,))
        coef[..., 0] = 1.0
        mag = np.zeros(shape + (n + 1,)) if bound else None
        dmag = np.zeros(shape + (n + 1,)) if bound else None
        count = np.zeros(n + 1)

        def add(col, term, err=None):  # coef[..., col] += term (and its magnitude)
            coef[..., col] += term
            if bound:
                mag[..., col] += np.abs(term)
                count[col] += 1
                if err is not None:
                    dmag[..., col] += _input_abs(err)

    def dense_result():
        if not bound:
            return coef, None
        mag[..., 0] = 1.0
        if bound == "abs":  # the absolute bound (finite where a sum cancels)
            return coef, (count + 4) * eps * mag + dmag
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = ((count + 4) * eps * mag + dmag) / np.abs(coef)
        rel[(coef == 0) & (mag == 0)] = 0.0  # exact zeros; a cancelled sum stays inf
        return coef, rel

    if not narrow:
        result = dense_result
    if N == 1:
        m = st.error_line  # max(L, d_h)
        add(1, -1.0)
        add(n - (m - L), _times(Ta, km[..., 0]),
            inexact(Ta, km[..., 0], None if dkm is None else dkm[..., 0]) if bound else None)
        if user == "human":
            add(n - (m - dh), Th * kh, inexact(Th, kh, dkh, "Th") if bound else None)
        if arm is not None:
            Tb = T * bh * kh
            for j, ci in enumerate(arm):  # c_j z^(m-j)
                add(n - (m - j), Tb * ci,
                    inexact(T * bh * ci, kh, dkh, "arm") if bound else None)
        return result()
    if user == "human":
        arm_T = None if arm is None else tuple(T * bh * kh * ci for ci in arm)
        dgam = None
        if bound:  # the human's terms' input errors, and the fixture's factors'
            dgam = dict(Ta=_GAIN_REL["Ta"] * eps, Th=_input_abs(inexact(Th, kh, dkh, "Th")),
                        km=dkm, Th_rel=_input_rel(inexact(Th, kh, dkh, "Th")),
                        arm=None if arm is None else tuple(
                            _input_abs(inexact(T * bh * ci, kh, dkh, "arm")) for ci in arm),
                        arm_rel=0.0 if arm is None else _input_rel(
                            inexact(T * bh, kh, dkh, "arm")))
        if narrow:
            return _lifted_coefficients(st, Ta, Th * kh, km, arm_T, shape, narrow=True,
                                        bound="max" if bound == "max" else True,
                                        inputs=dgam)
        return _lifted_coefficients(st, Ta, Th * kh, km, arm_T, shape, inputs=dgam,
                                    absolute=bound == "abs")
    q, rho = divmod(d, N)
    # core polynomial placed at the top; the rest are zero roots
    add(1, -1.0)
    K1 = km[..., :N - rho].sum(axis=-1)  # commands of frame j - q

    def sum_err(sl):
        return None if dkm is None else dkm[..., sl].sum(axis=-1) * (1.0 + N * eps)

    if rho:
        deg = q + L + 2
        add(deg - 1, _times(Ta, K1), inexact(Ta, K1, sum_err(slice(0, N - rho))) if bound else None)
        K2 = km[..., N - rho:].sum(axis=-1)
        add(deg, _times(Ta, K2), inexact(Ta, K2, sum_err(slice(N - rho, N))) if bound else None)
    else:
        deg = q + L + 1
        add(deg, _times(Ta, K1), inexact(Ta, K1, sum_err(slice(0, N))) if bound else None)
    if narrow:
        extra[0] = N  # the sums of N rotation factors
    else:
        count += N
    return result()


def _times(a, k):
    """``a * k``; ``a`` itself where ``k`` is the scalar 1 (the path's
    rotation factors: ``x * 1.0`` is ``x`` exactly, signed zeros and nan
    included), without a copy of the grid."""
    if np.ndim(k) == 0 and k == 1.0:
        return a
    return a * k


def _input_abs(err):
    """The absolute error ``g eps |base kappa| + |base| d kappa`` of a term
    from its inputs (``err`` from :func:`_structure_from`'s ``inexact``)."""
    kind, base, kappa, dkappa = err
    t = _GAIN_REL[kind] * np.finfo(float).eps * np.abs(base * kappa)
    return t if dkappa is None else np.abs(base) * dkappa + t


def _input_rel(err):
    """The largest relative error ``g eps + d kappa / |kappa|`` of a term
    from its inputs (over the cells; inf where ``kappa`` is 0)."""
    kind, _, kappa, dkappa = err
    r = _GAIN_REL[kind] * np.finfo(float).eps
    if dkappa is None:
        return r
    with np.errstate(divide="ignore", invalid="ignore"):
        q = _compact(np.asarray(dkappa)) / np.abs(_compact(np.asarray(kappa)))
    return r + float(np.max(np.where(np.isnan(q), np.inf, q), initial=0.0))


def _structure_coefficients(task, user, *, c, c_tau, k_d, force, servo_period,
                            servo_delay=0.0, sensor_period=None, sensor_latency=0.0,
                            human_gain=0.0, human_delay=0.0, error_scale=1.0,
                            arm_mass=0.0, arm_damping=0.0, arm_stiffness=0.0,
                            lever_arm=0.1, force_filter_hz=None,
                            virtual_mass=0.0, velocity_bandwidth_hz=None,
                            bound=False, narrow=False):
    """``characteristic_coefficients(..., method="structure")`` with the
    rounding bound: ``(coef, relerr)`` (see :func:`_structure_from`;
    ``bound=True``: a bound for every closed form; ``narrow=True``: only the
    columns that have a term)."""
    from .controller import controller_dynamics

    task = _as_task(task)
    if controller_dynamics(force_filter_hz, virtual_mass,
                           velocity_bandwidth_hz, task=_family(task)).active:
        raise ValueError(
            "method='structure' has no closed form with the controller "
            "elements (force_filter_hz, virtual_mass, velocity_bandwidth_hz)")

    arm = _arm_terms(task, user, arm_mass, arm_damping, arm_stiffness,
                     lever_arm, servo_period)
    p, shape, st, T, _ = _validate(
        task, user, c, c_tau, k_d, force, human_gain, error_scale,
        servo_period, servo_delay, sensor_period, sensor_latency, human_delay,
        arm=arm is not None)
    if not _derivation(task, user).beta_e_zero:
        raise ValueError(
            "method='structure' has no closed form when the fixture's "
            "velocity command depends on the true error (beta_e != 0)")
    return _structure_from(task, user, p, shape, st, T, arm, bound=bound, narrow=narrow)


def characteristic_coefficients(task, user, *, c, c_tau, k_d, force,
                                servo_period, servo_delay=0.0,
                                sensor_period=None, sensor_latency=0.0,
                                human_gain=0.0, human_delay=0.0,
                                error_scale=1.0, arm_mass=0.0,
                                arm_damping=0.0, arm_stiffness=0.0,
                                lever_arm=0.1, force_filter_hz=None,
                                virtual_mass=0.0, velocity_bandwidth_hz=None,
                                method="auto"):
    r"""Coefficients of ``det(z I - A)`` of the closed loop, vectorised.

    From the structure (exact closed forms, ``method="structure"``), with
    the rotation factors ``kappa`` of :func:`rotation_factors` (all 1 for
    the path):

    * ``N = 1``: with ``m = max(L, d_h)`` (``d_h = 0`` for the perfect user;
      at least 2 with the arm)

      .. math:: p(z) = z^{d+m}(z - 1) + T a \kappa(d+L)\, z^{m-L}
                + T h \kappa(d)\, z^{m-d_h}
                + T \beta_h \kappa(d) (c_0 z^m + c_1 z^{m-1} + c_2 z^{m-2}),

      the last term the arm's (``c_i`` of its backward differences, see
      :func:`plant_arrays`);

    * ``N > 1``, perfect user, ``d = qN + \rho`` (``0 <= \rho < N``): the
      frame-rate polynomial ``z^{q+L+1}(z-1) + T a(K_1 z + K_2)`` with
      ``K_1 = sum_{i < N-\rho} kappa(d+LN+i)`` and ``K_2`` the sum over
      the other ``\rho`` ticks (``N - \rho`` and ``\rho`` for the path),
      divided by ``z`` when ``\rho = 0``, times ``z`` to the remaining
      states (deadbeat servo-delay states).

    * ``N > 1``, human user: the lifted closed form of
      :func:`_lifted_coefficients` (products of the tick-rate polynomial at
      the ``N``-th roots of unity, expanded with exact integer weights).

    ``method="eig"`` forms the coefficients from the batched eigenvalues of
    the lifted ``A`` (their roots reproduce the poles); ``method="det"``
    interpolates ``det(w I - A)`` at the ``n + 1`` roots of unity (batched LU
    and an inverse DFT, independent of the eigenvalue solver); the two agree
    with the closed forms to about ``1e-14`` absolute.  Note
    that for the long human delay line (``n`` ~ 50) the small roots sit in
    coefficients of order ``1e-16``: use the eigenvalues (``closed_loop(...)
    .poles()``), not ``numpy.roots`` of these coefficients, for the poles.

    Parameters
    ----------
    task, user, c, c_tau, k_d, force, servo_period, servo_delay,
    sensor_period, sensor_latency, human_gain, human_delay, error_scale,
    arm_mass, arm_damping, arm_stiffness, lever_arm, force_filter_hz,
    virtual_mass, velocity_bandwidth_hz
        As for :func:`plant_arrays` (arrays broadcast).
    method : {"auto", "structure", "det", "eig"}
        ``"auto"`` uses the closed form where it exists (every model whose
        fixture command does not depend on the true error), else ``"eig"``.

    Returns
    -------
    coef : ndarray, shape (..., n + 1)
        Monic, highest power first (``numpy.roots`` order); ``n`` the number
        of states of :func:`plant_arrays`.

    Examples
    --------
    >>> import numpy as np
    >>> p = characteristic_coefficients("rcm", "perfect", c=5.0, c_tau=0.0,
    ...     k_d=0.5, force=0.2, servo_period=1/300, servo_delay=1/300)
    >>> np.round(p, 9)   # z^2 - z + T a kappa(1), kappa(1) = 1 - 1.3e-5
    array([ 1.        , -1.        ,  0.00333329])
    """
    if method not in ("auto", "structure", "det", "eig"):
        raise ValueError(f"method={method!r} is not one of ('auto', "
                         f"'structure', 'det', 'eig')")
    kw = dict(c=c, c_tau=c_tau, k_d=k_d, force=force,
              servo_period=servo_period, servo_delay=servo_delay,
              sensor_period=sensor_period, sensor_latency=sensor_latency,
              human_gain=human_gain, human_delay=human_delay,
              error_scale=error_scale, arm_mass=arm_mass,
              arm_damping=arm_damping, arm_stiffness=arm_stiffness,
              lever_arm=lever_arm, force_filter_hz=force_filter_hz,
              virtual_mass=virtual_mass,
              velocity_bandwidth_hz=velocity_bandwidth_hz)
    task = _as_task(task)
    arm = _arm_terms(task, user, arm_mass, arm_damping, arm_stiffness,
                     lever_arm, servo_period)
    p, shape, st, T, _ = _validate(
        task, user, c, c_tau, k_d, force, human_gain, error_scale,
        servo_period, servo_delay, sensor_period, sensor_latency, human_delay,
        arm=arm is not None)
    from .controller import controller_dynamics

    dynamic = controller_dynamics(force_filter_hz, virtual_mass,
                                  velocity_bandwidth_hz, task=_family(task)).active
    if dynamic and method == "structure":
        raise ValueError(
            "method='structure' has no closed form with the controller "
            "elements (force_filter_hz, virtual_mass, velocity_bandwidth_hz; "
            "allowed: method='det', 'eig' or 'auto')")
    closed_form = _derivation(task, user).beta_e_zero and not dynamic
    if method == "structure" and not closed_form:
        raise ValueError(
            "method='structure' has no closed form when the fixture's "
            "velocity command depends on the true error (beta_e != 0; "
            "allowed: method='det', 'eig' or 'auto')")
    if method == "eig" or (method == "auto" and not closed_form):
        A = plant_arrays(task, user, kind="closed", **kw).A
        return _poly_from_roots(np.linalg.eigvals(A))
    if method == "det":
        A = plant_arrays(task, user, kind="closed", **kw).A
        return _poly_by_interpolation(A)
    return _structure_from(task, user, p, shape, st, T, arm)[0]
