r"""Your own loop: exact stable gain sets, checked margins and root loci of a
discrete-time python-control system.

vfstab's analyses of the paper's two tasks rest on three numerical tools that
do not depend on the fixture at all: the D-decomposition of a loop that is
affine and of rank one in a scalar gain, the gain-crossover pencil and an
eigenvalue cross-check of every figure.  This module hands them to a user's
own loop ``L`` (a SISO :class:`control.StateSpace` or
:class:`control.TransferFunction` with ``dt > 0``), closed by the unit
negative feedback of ``k L``:

.. math::

    x^+ = A x + B e, \quad y = C x + D e, \quad e = r - k y
    \;\Rightarrow\;
    A_{cl}(k) = A - \frac{k}{1 + k D} B C = A + \gamma\, u v',
    \quad \gamma = \frac{-k}{1 + kD},\; u = B,\; v = C .

The closed-loop matrix is rank one in ``gamma``, a linear-fractional (Moebius)
function of ``k`` that is monotone on each side of the pole ``k = -1/D``
(where ``1 + kD = 0`` and the loop is not well posed: a boundary of every
stable set that contains no such ``k``).  A closed-loop root is on the unit
circle at ``z = e^{jw}`` only where ``Q(z) = v'(zI - A)^{-1} u`` is real, and
then at ``gamma = 1/Q(z)`` (the pencil of :mod:`analysis._common`, ``w = 0``
and ``w = pi`` included, which python-control 0.10.2's
:func:`control.stability_margins` misses at ``z = -1``).  The number of
unstable roots is constant between two consecutive crossing gains, so each
candidate piece is confirmed by the eigenvalues at an interior point, and
every finite boundary is located a second time by
:func:`scipy.optimize.brentq` on ``spectral radius - 1``.

The state-space route keeps hidden modes: an uncontrollable or unobservable
unstable mode of a :class:`~control.StateSpace` makes every gain unstable
(internal stability), as it should.  A transfer function has none.

Modules
-------
``analysis.loop_sets``
    :func:`loop_gain_intervals`: the exact stable gain set.
``analysis.loop_response``
    :func:`loop_margins`, :class:`LoopMargins`: the checked margins;
    :func:`loop_root_locus`, :class:`LoopRootLocus`: the root locus.
``analysis.loop_family``
    :func:`family_gain_intervals`, :func:`certify_family`,
    :class:`FamilyCertificate`: a family of loops.

Examples
--------
The loop ``L = 0.5 / (z^2 - z)`` closes to ``z^2 - z + 0.5 k``: stable for
``0 < k < 2`` (a root pair crosses ``|z| = 1`` at ``k = 2``), so its gain
margin is 2 (python-control 0.10.2 reports it as infinite):

>>> import control
>>> L = control.tf([0.5], [1.0, -1.0, 0.0], 1.0)
>>> s = loop_gain_intervals(L)
>>> [(round(lo, 12), round(hi, 12)) for lo, hi in s.intervals]
[(0.0, 2.0)]
>>> round(loop_margins(L).gain_margin, 12)
2.0
"""

from __future__ import annotations

# the private names are imported from here by analysis.mimo
from .loop_family import FamilyCertificate, certify_family, family_gain_intervals
from .loop_response import LoopMargins, LoopRootLocus, loop_margins, loop_root_locus
from .loop_sets import _NOTE, _TOL, _assemble, _check_bounds, loop_gain_intervals  # noqa: F401

__all__ = ["FamilyCertificate", "LoopMargins", "LoopRootLocus", "certify_family",
           "family_gain_intervals", "loop_gain_intervals", "loop_margins", "loop_root_locus"]
