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

Modules
-------
``analysis.tick_model``
    :func:`tick_family`, :class:`TickFamily`: the phase matrices over a box;
    :func:`sin_difference_range`, :func:`mean_cos_range`: the rotation
    factor's range.
``analysis.tick_lyapunov``
    :func:`check_periodic`, :func:`periodic_lyapunov`: the periodic
    Lyapunov certificate (the numpy check, the SDP).

Examples
--------
>>> fam = tick_family("path", "perfect", k_d=0.05, box={"force": (1.0, 4.0)})
>>> fam.n_phases, [v.shape for v in fam.phases[:2]]
(10, [(2, 5, 3), (2, 5, 5)])
"""

from __future__ import annotations

from .tick_lyapunov import MAX_SDP_VARIABLES, PeriodicCheck, check_periodic, periodic_lyapunov
from .tick_model import TickFamily, mean_cos_range, sin_difference_range, tick_family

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
