r"""Stability margins of a fixture design, each checked by eigenvalues.

The loop is :func:`symbolic.fixture_loop`, broken at the fixture's error
input: ``L(z) = a P(z)`` with the fixture loop gain
``a = c (1 - c_tau) F s g``, ``g = k_d / (1 - k_d)``, the human loop closed
inside ``P``.  A gain margin is therefore a factor on ``a`` (equivalently on
``g``, the only place ``k_d`` enters), and the closed loop is
``control.feedback(L, 1)``.  In the rank-one form of :mod:`analysis.stability`
the closed-loop matrix is ``A0 + g u v'`` and ``L(z) = -g Q(z)`` with
``Q(z) = v'(zI - A0)^{-1} u``.

Figures and how each is obtained and checked
--------------------------------------------
gain margin (upper, and lower where there is one)
    From the exact stable ``k_d`` set: the ends of the piece containing
    ``k_d``, converted to factors on ``g``.  Checked: the spectral radius of
    the closed loop at ``gm * g`` is 1; compared with
    :func:`control.stability_margins`, whose phase crossovers exclude
    ``z = -1`` in python-control 0.10.2 (its ``_z_filter`` keeps
    ``0 <= angle < pi``): a loop that goes unstable through ``z = -1``
    gets an infinite gain margin there.  The ``z = -1`` crossing is
    computed here directly (``L(-1)`` is real) and the minimum taken.
phase margin and crossover frequency
    Gain crossovers ``|L(e^{jw})| = 1`` from the eigenvalues of a linear
    pencil (:func:`analysis._common._gain_crossovers`), polished by Newton's
    method; ``PM = 180 + angle L`` wrapped to ``(-180, 180]`` at the
    crossover with the smallest ``|PM|``.  Checked: the loop rotated by
    ``e^{-j PM}`` has a closed-loop eigenvalue at ``e^{j w_c dt}``.
delay margin
    ``min_i (PM_i mod 360 deg) / w_i`` over the crossovers (s): the smallest
    extra loop delay that puts a root on the unit circle.  And the largest
    number of extra whole loop samples (``dt``, a tick or a frame) such that
    every delay ``0 .. k`` samples keeps the closed loop stable, checked by
    the eigenvalues of the loop with a ``k``-sample delay line.
disk margin (balanced, skew 0)
    ``alpha = 1 / max_w |S(e^{jw}) - 1/2|``, ``S = 1 / (1 + L)``, on a
    grid of 4096 frequencies refined by a bounded scalar search; with the
    disk-based gain and phase margins.  ``Q`` is evaluated on the grid from
    one complex Schur form ``A0 = Z R Z^H`` (:func:`_q_on_grid`): a
    triangular back substitution vectorised over the frequencies, ``O(K n^2)``
    time and ``O(K n)`` memory for ``K`` frequencies and ``n`` states
    (solving ``(zI - A0) x = u`` batched over the grid needs ``K n^2``
    complex numbers: 6 GB for the 302 states of a 1 ms servo with a 0.3 s
    human delay).  Checked: the loop times the critical disk point has a
    closed-loop eigenvalue at the peak frequency.

python-control's own figures
----------------------------
With ``python_control=True`` (or ``"auto"`` for loops of at most
``_CONTROL_MAX_ORDER`` states) :func:`control.stability_margins` and
:func:`control.disk_margins` run on the same loop as a cross-check, and
:attr:`Margins.control` holds their raw output.  They are *not* vfstab's
figures: python-control 0.10.2 misses the phase crossover at ``z = -1``
(``gm = inf`` where the loop goes unstable through ``z = -1``), reports
spurious crossovers on high-order loops from its polynomial method (PM
-18.5 deg at 46.5 rad/s on path/human, whose only crossover is at
11.24 rad/s) and ``gm = 1e-15`` for the path without latency.
:attr:`Margins.control_agreement` compares each of its figures with the
checked one (``agrees`` False flags a disagreement), and
:meth:`Margins.to_dict` leaves the raw figures out unless asked.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._common import (
    _affine_rank_one,
    _g_from_kd,
    _gain_crossovers,
    _q_on_circle,
    _spectral_radius,
    _STRUCTURE_RTOL,
)
from ._memo import shared
from .stability import StabilityWarning, _design, _plant, stable_kd_intervals

__all__ = ["Margins", "margins", "nyquist_frequency_gain_margin", "nyquist_gain_margin"]

_DISK_GRID = 4096

#: Largest loop order on which ``python_control="auto"`` runs python-control's
#: cross-check (its frequency response solves one dense ``n x n`` system per
#: frequency, and its margins go through a transfer function of degree ``n``).
_CONTROL_MAX_ORDER = 100

#: Relative tolerance of :attr:`Margins.control_agreement` (python-control's
#: figures come from polynomial roots and a frequency grid; 1e-4 relative,
#: 1e-3 deg for angles, separates their accuracy from their failures, which
#: are off by factors or by whole crossovers).
_AGREE_RTOL = 1e-4
_AGREE_DEG = 1e-3

#: Largest loop order (states plus extra delay samples) whose eigenvalues
#: confirm the whole-sample delay margin.  Above it the margin is the
#: frequency-domain count ``ceil(delay_margin_s / dt) - 1`` (exact for the
#: linear loop when the crossover that sets ``delay_margin_s`` is the only one
#: reached), and ``checks["delay_samples_method"]`` says so: an ``eigvals`` of
#: order 5000 (the cone at k_d = 0.08, ~5400 samples) would take minutes.
_MAX_DELAY_CHECK_ORDER = 800


def _json_ready(x):
    """``x`` with numpy scalars as Python numbers and inf/nan as None (nested)."""
    if isinstance(x, dict):
        return {k: _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _crossing_frequency(sset, value):
    """The frequency (rad/s) of the crossing of the stable set ``sset``
    (:class:`analysis.stability.StableSet`) at the end ``value`` (the last
    one listed there), nan if it lists none: the phase crossover of a gain
    margin taken from the set's end."""
    wpc = math.nan
    for c in sset.crossings:
        if c.value == value:
            wpc = c.frequency
    return wpc


@dataclass(frozen=True)
class Margins:
    """Stability margins of one design.

    Infinite figures mean "no crossing": e.g. ``gain_margin = inf`` when
    no gain factor above 1 destabilises the loop.  For an unstable design
    the margin fields are None (margins measure a distance to instability).

    Attributes
    ----------
    stable : bool
        Spectral radius of the closed loop < 1.
    spectral_radius : float
        Of the (lifted) closed-loop matrix.
    k_d : float
        The design's gain.
    gain_margin : float or None
        Upper factor on the fixture loop gain ``a`` (equivalently ``g``)
        to the nearest instability (>= 1, inf if none).
    lower_gain_margin : float or None
        Lower factor (< 1) where decreasing the gain destabilises the loop
        at a positive gain; None if not.
    phase_crossover_frequency : float
        Frequency of the upper gain-margin crossing (rad/s; nan if none).
    phase_margin_deg : float or None
        Phase margin (deg), at the gain crossover with the smallest
        ``|PM|``; inf without a gain crossover.
    crossover_frequency : float
        Its gain-crossover frequency (rad/s; nan if none).
    delay_margin_s : float or None
        Extra continuous loop delay to the first unit-circle root (s).
    delay_margin_samples : int or None
        Largest ``k`` such that ``0 .. k`` extra whole samples of ``dt``
        all keep the loop stable (eigenvalues, for loops of order up to
        ``_MAX_DELAY_CHECK_ORDER``; above it the frequency-domain count,
        see ``checks["delay_samples_method"]``).  None if no gain crossover
        (never reached).
    disk_margin : float or None
        Balanced disk margin ``alpha`` (skew 0).
    disk_gain_margin : float or None
        Disk-based gain margin factor ``(1 + alpha/2) / (1 - alpha/2)``
        (inf for ``alpha >= 2``).
    disk_phase_margin_deg : float or None
        Disk-based phase margin (deg).
    kd_min, kd_max : float or None
        Ends of the stable ``k_d`` piece containing ``k_d``.
    dt : float
        Sampling time of the loop (s).
    control : dict
        python-control's *raw, unchecked* figures: ``gm``, ``pm``, ``wpc``,
        ``wgc`` from :func:`control.stability_margins`, ``dm`` from
        :func:`control.disk_margins`, ``warnings`` it raised; ``skipped``
        (a reason) when the cross-check did not run.  Known to be wrong on
        some loops (module docstring): read :attr:`control_agreement`.
    checks : dict
        Residuals of the eigenvalue cross-checks (see module docstring).
    mimo : analysis.mimo.MimoMargins or None
        For a coupled ``m x m`` fixture (:mod:`analysis.coupled`): every
        channel's loop-at-a-time margins and the multiloop disk margin; the
        fields above are then the smallest over the channels (the gain
        margin also over the common factor on every channel at once) and
        the multiloop disk margin.  None for a scalar loop.
    """

    stable: bool
    spectral_radius: float
    k_d: float
    gain_margin: float | None
    lower_gain_margin: float | None
    phase_crossover_frequency: float
    phase_margin_deg: float | None
    crossover_frequency: float
    delay_margin_s: float | None
    delay_margin_samples: int | None
    disk_margin: float | None
    disk_gain_margin: float | None
    disk_phase_margin_deg: float | None
    kd_min: float | None
    kd_max: float | None
    dt: float
    control: dict = field(default_factory=dict, compare=False)
    checks: dict = field(default_factory=dict, compare=False)
    mimo: object = field(default=None, compare=False)

    @property
    def verified(self):
        """True when the design is stable *and* inside a piece of the exact
        stable ``k_d`` set (:attr:`kd_min`, :attr:`kd_max` set): the margins
        are then the checked distances to that set's boundary.  A design
        that is stable by its spectral radius but in no piece is not
        verified (the two methods disagree)."""
        return bool(self.stable and self.kd_min is not None
                    and self.kd_max is not None)

    @property
    def proved(self):
        """True when the stable verdict is proved: :attr:`verified`, and
        ``k_d`` farther than the exact set's tolerance from the open ends of
        its piece (:meth:`analysis.stability.StableSet.proved_piece`; a
        ``k_d`` in that band, ``checks["within_end_tolerance"]``, is in the
        piece but not proved stable)."""
        return bool(self.verified and "within_end_tolerance" not in self.checks)

    @property
    def control_agreement(self):
        """python-control's figures against vfstab's checked ones.

        Returns
        -------
        dict
            ``name -> {"python_control": x, "vfstab": y, "agrees": bool}``
            for ``gm`` (upper gain margin), ``wpc`` (its frequency, rad/s),
            ``pm`` (deg), ``wgc`` (rad/s), ``dm`` (disk margin); ``agrees``
            is True when both are infinite (or both undefined) or they match
            to ``_AGREE_RTOL`` relative (``_AGREE_DEG`` for ``pm``).  Empty
            when python-control did not run.  ``sm`` (python-control's
            stability margin) has no vfstab counterpart and is not listed.
        """
        if not self.control or "skipped" in self.control or "error" in self.control:
            return {}
        ours = {"gm": self.gain_margin, "wpc": self.phase_crossover_frequency,
                "pm": self.phase_margin_deg, "wgc": self.crossover_frequency,
                "dm": self.disk_margin}
        out = {}
        for key, mine in ours.items():
            theirs = self.control.get(key, math.nan)
            out[key] = {"python_control": theirs, "vfstab": mine,
                        "agrees": _agrees(theirs, mine, key)}
        return out

    def to_dict(self, *, control=False):
        """JSON-ready dict; infinite and nan figures become None.

        Parameters
        ----------
        control : bool, optional
            Include python-control's cross-check as ``"control"``: each
            figure of :attr:`control_agreement` (``python_control``,
            ``vfstab``, ``agrees``) and its ``warnings``.  Default False:
            python-control's raw figures are not vfstab's results and some
            are known to be wrong (module docstring).
        """
        clean = _json_ready
        keys = ("stable", "spectral_radius", "k_d", "gain_margin", "lower_gain_margin",
                "phase_crossover_frequency", "phase_margin_deg", "crossover_frequency",
                "delay_margin_s", "delay_margin_samples", "disk_margin",
                "disk_gain_margin", "disk_phase_margin_deg", "kd_min", "kd_max", "dt")
        out = {k: clean(getattr(self, k)) for k in keys}
        out["verified"] = self.verified
        out["proved"] = self.proved
        if control:
            agree = self.control_agreement
            out["control"] = clean(dict(
                agree, warnings=list(self.control.get("warnings", [])),
                **{k: self.control[k] for k in ("skipped", "error")
                   if k in self.control}))
            out["control_disagrees"] = sorted(
                k for k, v in agree.items() if not v["agrees"])
        out["checks"] = clean(dict(self.checks))
        if self.mimo is not None:
            out["mimo"] = self.mimo.to_dict()
        return out


def _agrees(theirs, mine, key):
    """python-control's figure ``theirs`` against vfstab's ``mine``."""
    theirs = math.nan if theirs is None else float(theirs)
    mine = math.nan if mine is None else float(mine)
    if math.isnan(theirs) or math.isnan(mine):
        return math.isnan(theirs) and math.isnan(mine)
    if math.isinf(theirs) or math.isinf(mine):
        return theirs == mine
    if key == "pm":
        return abs(theirs - mine) <= _AGREE_DEG
    return abs(theirs - mine) <= _AGREE_RTOL * max(abs(mine), abs(theirs))


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def _rank_one(task, user, design):
    """``(A0, u, v, dt)`` with ``A(g) = A0 + g u v'``, checked numerically."""
    kd_s = np.array([0.0, 0.5, 0.2, 0.75])
    pa = _plant(task, user, design, k_d=kd_s)
    A0, u, v, aerr, rerr = _affine_rank_one(pa.A[None], _g_from_kd(kd_s))
    if not (aerr[0] < _STRUCTURE_RTOL and rerr[0] < _STRUCTURE_RTOL):
        raise RuntimeError(
            f"the closed loop is not affine and rank one in g = k_d/(1-k_d) "
            f"(misfit {aerr[0]:.2g}, rank ratio {rerr[0]:.2g}): the model "
            f"contract of symbolic.plant_arrays is broken")
    return A0[0], u[0], v[0], pa.dt


def _loop_response(A0, u, v, g, w):
    """``L(e^{jw}) = -g Q(e^{jw})`` for an array of ``w`` (rad/sample)."""
    w = np.asarray(w, dtype=float)
    K = w.size
    A0k = np.broadcast_to(A0, (K,) + A0.shape)
    uk = np.broadcast_to(u, (K,) + u.shape)
    vk = np.broadcast_to(v, (K,) + v.shape)
    q, _ = _q_on_circle(A0k, uk, vk, w)
    return -g * q


def _q_on_grid(A0, u, v):
    """``w -> Q(e^{jw})`` from one complex Schur form of ``A0``.

    ``A0 = Z R Z^H`` (:func:`scipy.linalg.schur`, backward stable, also for
    the nilpotent Jordan blocks of delay lines) turns every
    ``(zI - A0) x = u`` into the triangular ``(zI - R) y = Z^H u``, solved by
    back substitution for all frequencies at once: ``O(K n^2)`` time and
    ``O(K n)`` memory for ``K`` frequencies (``Q = (v' Z) y``).  Exactly
    singular points give inf or nan.
    """
    from scipy.linalg import schur

    R, Z = schur(np.asarray(A0, dtype=complex), output="complex")
    b = Z.conj().T @ np.asarray(u, dtype=complex)
    c = np.asarray(v, dtype=complex) @ Z
    diag = np.diag(R).copy()

    def q(w):
        z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)))
        n = b.size
        # one row per state: each step reads whole contiguous rows
        y = np.zeros((n, z.size), dtype=complex)
        with np.errstate(all="ignore"):
            for i in range(n - 1, -1, -1):
                y[i] = (b[i] + R[i, i + 1:] @ y[i + 1:]) / (z - diag[i])
        return c @ y

    return q


def _nearest_eig_distance(A0, u, v, kappa, z):
    """``min |lambda - z|`` over the eigenvalues of ``A0 + kappa u v'``."""
    lam = np.linalg.eigvals(A0 + kappa * np.outer(u, v))
    return float(np.min(np.abs(lam - z)))


def _delayed_rho(A0, u, v, g, k):
    """Spectral radius of the loop with ``k`` extra samples of delay."""
    n = A0.shape[0]
    A = np.zeros((n + k, n + k))
    if k == 0:
        return float(_spectral_radius(A0 + g * np.outer(u, v)))
    A[:n, :n] = A0
    A[:n, n + k - 1] = u
    A[n, :n] = g * v
    for i in range(1, k):
        A[n + i, n + i - 1] = 1.0
    return float(_spectral_radius(A))


def nyquist_frequency_gain_margin(loop):
    """Gain factor that puts a closed-loop root at ``z = -1`` (Nyquist frequency).

    Only the crossing at ``z = -1`` is considered: this is the one that
    python-control 0.10.2 :func:`control.stability_margins` misses, and
    :func:`margins` adds it to python-control's figures for their
    comparison.  It is *not* the gain margin of a loop whose phase crosses
    -180 deg elsewhere (``0.5/(z^2 - z)``: inf here, gain margin 2 at
    ``z = e^{j pi/3}``); :func:`analysis.loops.loop_margins` gives that, over
    every phase crossover.

    ``L(-1)`` is real for a real system; where it is negative the factor
    ``1 / |L(-1)|`` puts a closed-loop root at ``z = -1``.

    Parameters
    ----------
    loop : control.LTI
        Discrete-time SISO loop transfer function (``dt > 0``).

    Returns
    -------
    float
        ``1 / |L(-1)|`` if ``L(-1) < 0``, else inf.

    Examples
    --------
    >>> import control
    >>> L = control.tf([1.0], [1.0, -1.0], 0.01)      # T a / (z - 1), T a = 1
    >>> nyquist_frequency_gain_margin(L)                # unstable at T a = 2
    2.0
    >>> nyquist_frequency_gain_margin(control.tf([0.5], [1.0, -1.0, 0.0], 1.0))
    inf
    """
    if not loop.isdtime(strict=True):
        raise ValueError("loop must be a discrete-time system (dt > 0)")
    with np.errstate(all="ignore"):
        val = complex(np.squeeze(loop(-1.0)))
    if not np.isfinite(val) or val.real >= 0:
        return math.inf
    return float(1.0 / abs(val.real))


def nyquist_gain_margin(loop):
    """Deprecated name of :func:`nyquist_frequency_gain_margin`.

    It checks ``z = -1`` only, which the old name did not say; for the gain
    margin over every phase crossover use
    :func:`analysis.loops.loop_margins`.
    """
    warnings.warn(
        "nyquist_gain_margin checks z = -1 only and is renamed "
        "nyquist_frequency_gain_margin; analysis.loop_margins(loop).gain_margin "
        "is the gain margin over every phase crossover", DeprecationWarning,
        stacklevel=2)
    return nyquist_frequency_gain_margin(loop)


def _control_figures(loop, omega, tight):
    """python-control's own margins, its warnings captured."""
    import control

    out = {}
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        with np.errstate(all="ignore"):
            gm, pm, sm, wpc, wgc, wms = control.stability_margins(loop)
            gms = control.stability_margins(loop, returnall=True)[0]
            if tight:
                dm, dgm, dpm = control.disk_margins(loop, omega)
            else:
                dm = dgm = dpm = math.nan
    out.update(gm=float(gm), pm=float(pm), sm=float(sm), wpc=float(wpc),
               wgc=float(wgc), gm_all=[float(x) for x in np.atleast_1d(gms)],
               dm=float(dm), dgm_db=float(dgm), dpm_deg=float(dpm))
    out["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in rec})
    return out


# --------------------------------------------------------------------------
# public
# --------------------------------------------------------------------------
def _check_scalars(params):
    """Every model keyword given must be one real number (no str, bool,
    array or None): the message names the argument, its value and what is
    allowed."""
    for key, value in params.items():
        ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
        if not ok and isinstance(value, np.ndarray) and value.ndim == 0 \
                and np.issubdtype(value.dtype, np.number) \
                and not np.issubdtype(value.dtype, np.bool_) \
                and not np.iscomplexobj(value):
            ok = True
        if not ok:
            what = (f"an array of shape {value.shape}" if isinstance(value, np.ndarray)
                    else type(value).__name__)
            hint = " (use analysis.stable_kd_intervals_batch or a loop for many designs)" \
                if isinstance(value, np.ndarray) else ""
            raise TypeError(
                f"{key}={value!r} must be one real number (got {what}); allowed: "
                f"{'[0, 1)' if key == 'k_d' else 'a finite real in its documented range'}"
                f"{hint}")


def margins(task, user, *, python_control="auto", delay_samples=True, **params):
    """Gain, phase, delay and disk margins of a design, eigenvalue-checked.

    Parameters
    ----------
    task : {"rcm", "path"}
    user : {"perfect", "human"}
    python_control : {"auto", True, False}, optional
        Run python-control's :func:`control.stability_margins` and
        :func:`control.disk_margins` as a cross-check (:attr:`Margins.control`,
        compared in :attr:`Margins.control_agreement`).  ``"auto"``
        (default): only for loops of at most ``_CONTROL_MAX_ORDER`` (100)
        states, where it takes well under a second.  None of vfstab's
        figures depends on it.
    delay_samples : bool, optional
        Confirm the whole-sample delay margin by eigenvalues (default;
        :attr:`Margins.delay_margin_samples`).  The check walks the extra
        delay one sample at a time from ``ceil(delay_margin_s / dt) - 1``
        while the loop stays stable, up to a loop order of
        ``_MAX_DELAY_CHECK_ORDER``, one eigenvalue problem of that order a
        step: minutes where the loop stays stable far beyond its delay
        margin.  ``False`` skips it (``delay_margin_samples`` None,
        ``checks["delay_samples_method"]`` says so); every other figure is
        the same (the design searches' inner evaluations, which read the
        gain, phase and delay margins only).  The point loop's only: an
        operator box's and a coupled fixture's margins have no such check.
    **params
        The keywords of :func:`symbolic.closed_loop`, ``k_d`` included;
        defaults from :func:`models.params.paper_design`.  Each a real
        number (``k_d`` in [0, 1)).

    Returns
    -------
    Margins

    Raises
    ------
    ValueError
        Invalid values (the message names the argument and its range).
    TypeError
        Unknown keywords; a value that is not one real number (a string,
        an array, None, a bool).

    Examples
    --------
    The cone without servo delay, ``L = T a / (z - 1)`` with ``T a = 0.5``:
    unstable at ``T a = 2`` through ``z = -1`` (a gain margin of 4, which
    python-control 0.10.2 reports as infinite), phase margin
    ``90 - asin(T a / 2)`` deg (up to the cone's rotation factor
    ``sin(alpha)/alpha = 1 - 1.9e-6`` on ``a``, see
    :func:`symbolic.rotation_factors`).

    >>> g = 0.5 / (5.0 * 0.2 / 300)
    >>> m = margins("rcm", "perfect", servo_delay=0.0, k_d=g / (1 + g))
    >>> m.stable, round(m.gain_margin, 4), round(m.phase_margin_deg, 4)
    (True, 4.0, 75.5225)

    python-control's own gain margin of this loop disagrees (it misses the
    crossing at ``z = -1``), and the result says so:

    >>> m.control_agreement["gm"]["agrees"], m.control_agreement["pm"]["agrees"]
    (False, True)
    """
    import symbolic

    from . import robust

    from .coupled import is_coupled

    if not isinstance(delay_samples, bool):
        raise ValueError(f"delay_samples={delay_samples!r} is not one of (True, False)")
    coupled = is_coupled(task, user)
    if robust.is_box(params):  # (a coupled fixture's robust set: analysis.coupled_box)  # an operator box: worst over it
        return robust.robust_margins(task, user, **params)
    if python_control not in ("auto", True, False):
        raise ValueError(f"python_control={python_control!r} is not one of "
                         f"('auto', True, False)")
    _check_scalars(params)
    design = _design(task, user, params, func="margins")
    if coupled:  # the m x m loop: loop-at-a-time and multiloop disk margins
        from .coupled import coupled_margins

        return coupled_margins(task, user, design, python_control=python_control)
    k_d = float(design.pop("k_d"))
    rest = dict(design)
    kw = dict(design, k_d=k_d)
    A0, u, v, dt = _rank_one(task, user, design)
    g = float(_g_from_kd(k_d))
    rho = float(_spectral_radius(_plant(task, user, design, k_d=np.array([k_d])).A)[0])
    stable = rho < 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        # the set does not depend on k_d: one per operator in a design search
        sset = shared(stable_kd_intervals, task, user, **rest)
    # a set the spot check could not certify verifies nothing (verified False)
    piece = sset.piece(k_d) if sset.certified else None
    checks = {}
    if piece is not None and sset.proved_piece(k_d) is None:
        # in a piece but within the set's tolerance of an open end: the set
        # does not prove it (StableSet.proved_piece); Margins.proved is False
        checks["within_end_tolerance"] = float(sset.tolerance)
    ctrl = {}
    if piece is not None and not stable and rho <= 1.0 + 1e-12:
        # inside an exact piece, within rounding of an exact end (radius
        # 1 - O(k_d), k_d = 1e-300): stable by the exact set (verified)
        checks["spectral_radius_rounds_to_1"] = True
        stable = True
    none = dict(gain_margin=None, lower_gain_margin=None, phase_margin_deg=None,
                delay_margin_s=None, delay_margin_samples=None, disk_margin=None,
                disk_gain_margin=None, disk_phase_margin_deg=None)
    loop_off = g == 0.0 or not np.any(u)  # k_d = 0, or a = 0 (c_tau = 1)
    if not stable or piece is None or loop_off:
        if stable and loop_off:  # L = 0: nothing to lose; |S - 1/2| = 1/2
            none = dict(gain_margin=math.inf, lower_gain_margin=None,
                        phase_margin_deg=math.inf, delay_margin_s=math.inf,
                        delay_margin_samples=None, disk_margin=2.0,
                        disk_gain_margin=math.inf, disk_phase_margin_deg=90.0)
        return Margins(stable=stable, spectral_radius=rho, k_d=k_d,
                       phase_crossover_frequency=math.nan, crossover_frequency=math.nan,
                       kd_min=piece[0] if piece else None,
                       kd_max=piece[1] if piece else None, dt=dt, control=ctrl,
                       checks=checks, **none)
    kd_min, kd_max = piece
    # ---- gain margins from the exact stable set
    g_hi = float(_g_from_kd(kd_max)) if kd_max < 1.0 else math.inf
    g_lo = float(_g_from_kd(kd_min))
    gm = g_hi / g
    lgm = g_lo / g if g_lo > 0 else None
    wpc = _crossing_frequency(sset, kd_max)
    if math.isfinite(gm):
        r_hi = float(_spectral_radius(_plant(task, user, design, k_d=np.array([kd_max])).A)[0])
        checks["gain_margin_rho_minus_1"] = r_hi - 1.0
    if lgm is not None:
        r_lo = float(_spectral_radius(_plant(task, user, design, k_d=np.array([kd_min])).A)[0])
        checks["lower_gain_margin_rho_minus_1"] = r_lo - 1.0
    # ---- phase margin and delay margin
    wc = _gain_crossovers(A0, u, v, g)
    if wc.size:
        Lc = _loop_response(A0, u, v, g, wc)
        pm_all = np.degrees(np.angle(-Lc))  # 180 + angle(L) wrapped to (-180, 180]
        i = int(np.argmin(np.abs(pm_all)))
        pm, w_c = float(pm_all[i]), float(wc[i])
        with np.errstate(divide="ignore"):
            lag = np.mod(np.radians(pm_all), 2 * np.pi)
            dm_all = np.where(wc > 0, lag / (wc / dt), np.inf)
        dms = float(np.min(dm_all))
        rot = np.exp(-1j * np.radians(pm))
        checks["phase_margin_eig_distance"] = _nearest_eig_distance(
            A0, u, v, g * rot, np.exp(1j * w_c))
        # whole-sample delay margin: k* = largest k with k dt < dms, then walk
        if math.isfinite(dms):
            cache = {}

            def rho_k(k):
                if k not in cache:
                    cache[k] = _delayed_rho(A0, u, v, g, k)
                return cache[k]

            k = max(0, math.ceil(dms / dt - 1e-12) - 1)
            if not delay_samples:
                ksamp = None
                checks["delay_samples_method"] = "not computed (delay_samples=False)"
            elif A0.shape[0] + k + 1 > _MAX_DELAY_CHECK_ORDER:
                ksamp = k
                checks["delay_samples_method"] = (
                    f"frequency domain (loop order {A0.shape[0] + k + 1} > "
                    f"{_MAX_DELAY_CHECK_ORDER}: eigenvalue check skipped)")
            else:
                while k > 0 and rho_k(k) >= 1.0:
                    k -= 1
                limit = _MAX_DELAY_CHECK_ORDER - A0.shape[0] - 1
                while k < limit and rho_k(k + 1) < 1.0:
                    k += 1
                ksamp = k
                checks["delay_samples_method"] = "eigenvalues"
                checks["delay_samples_rho_at_k"] = rho_k(k)
                checks["delay_samples_rho_at_k_plus_1"] = rho_k(k + 1)
        else:
            ksamp = None
        w_c_rad_s = w_c / dt
    else:
        pm, w_c_rad_s, dms, ksamp = math.inf, math.nan, math.inf, None
    # ---- disk margin
    wgrid = np.unique(np.concatenate([
        np.geomspace(1e-6, np.pi, _DISK_GRID // 2),
        np.linspace(np.pi / _DISK_GRID, np.pi, _DISK_GRID // 2), wc]))

    q_grid = _q_on_grid(A0, u, v)

    def s_dev(w):
        L = -g * q_grid(w)
        with np.errstate(all="ignore"):
            return np.abs((1.0 - L) / (2.0 * (1.0 + L)))

    dev = s_dev(wgrid)
    j = int(np.nanargmax(dev))
    from scipy.optimize import minimize_scalar

    lo_w = wgrid[max(j - 1, 0)]
    hi_w = wgrid[min(j + 1, wgrid.size - 1)]
    if hi_w > lo_w:
        res = minimize_scalar(lambda w: -float(s_dev(w)[0]), bounds=(lo_w, hi_w),
                              method="bounded", options={"xatol": 1e-12})
        w_pk, peak = (float(res.x), -float(res.fun)) if -res.fun > dev[j] else (wgrid[j], dev[j])
    else:
        w_pk, peak = wgrid[j], dev[j]
    alpha = float(1.0 / peak)
    if alpha < 2.0:
        dgm = (1 + alpha / 2) / (1 - alpha / 2)
        dpm = math.degrees(math.acos(min(1.0, 2.0 / (dgm + 1.0 / dgm))))
    else:
        dgm, dpm = math.inf, 90.0
    Lpk = _loop_response(A0, u, v, g, np.array([w_pk]))[0]
    checks["disk_margin_eig_distance"] = _nearest_eig_distance(
        A0, u, v, g * (-1.0 / Lpk), np.exp(1j * w_pk))
    # ---- python-control, and the z = -1 crossing it misses
    order = A0.shape[0]
    run = python_control is True or (python_control == "auto"
                                     and order <= _CONTROL_MAX_ORDER)
    # the loop's state space against its rank-one form: python-control's
    # evaluation when it runs anyway, else C (zI - A)^-1 B + D of the same
    # matrices (python-control, ~1-2 s to import, only where it is used)
    if run:
        loop = symbolic.fixture_loop(task, user, **kw)

        def response(zz):
            return complex(np.squeeze(loop(zz)))
    else:
        pa = symbolic.plant_arrays(task, user, kind="loop", **kw)

        def response(zz):
            M = zz * np.eye(pa.A.shape[-1]) - pa.A
            return complex((pa.C @ np.linalg.solve(M, pa.B) + pa.D)[0, 0])
    Lq = _loop_response(A0, u, v, g, np.array([0.37, 2.1]))
    with np.errstate(all="ignore"):
        Lc_ = np.array([response(np.exp(1j * w)) for w in (0.37, 2.1)])
    checks["fixture_loop_vs_rank_one"] = float(np.max(np.abs(Lc_ - Lq) / np.abs(Lq)))
    if not run:
        ctrl = dict(skipped=(
            "python_control=False" if python_control is False else
            f"loop order {order} > {_CONTROL_MAX_ORDER} (python_control='auto')"))
    else:
        try:
            ctrl = _control_figures(loop, wgrid[wgrid > 1e-6] / dt, tight=True)
        except Exception as exc:  # python-control's figures are a cross-check only
            ctrl = dict(gm=math.nan, pm=math.nan, sm=math.nan, wpc=math.nan,
                        wgc=math.nan, gm_all=[], dm=math.nan, dgm_db=math.nan,
                        dpm_deg=math.nan, warnings=[],
                        error=f"{type(exc).__name__}: {exc}")
        gm_pi = nyquist_frequency_gain_margin(loop)
        ctrl["gm_nyquist"] = gm_pi
        uppers = [x for x in ctrl["gm_all"] + [gm_pi] if x > 1.0]
        ctrl["gm_upper_min"] = min(uppers) if uppers else math.inf
        if math.isfinite(gm):
            checks["gain_margin_vs_control"] = abs(ctrl["gm_upper_min"] - gm) / gm
    return Margins(stable=True, spectral_radius=rho, k_d=k_d, gain_margin=gm,
                   lower_gain_margin=lgm, phase_crossover_frequency=wpc,
                   phase_margin_deg=pm, crossover_frequency=w_c_rad_s,
                   delay_margin_s=dms, delay_margin_samples=ksamp,
                   disk_margin=alpha, disk_gain_margin=dgm,
                   disk_phase_margin_deg=dpm, kd_min=kd_min, kd_max=kd_max, dt=dt,
                   control=ctrl, checks=checks)
