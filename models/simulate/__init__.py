r"""Discrete-time simulator of the paper's two tasks (sections IV and V).

:func:`simulate` runs the RCM cone or the sine (or straight) path with the
guidance virtual fixture of eqs. (8) and (11) (:mod:`models.fixture`), a
kinematic velocity-controlled robot (:mod:`models.robot`), a sampled error
sensor (:mod:`models.sensors`) and a perfect or human user
(:mod:`models.users`), for a duration, to the path's end point, or for a
number of cone revolutions.  Keyword names are the canonical keywords of the
project (``c, c_tau, k_d, force, servo_period, servo_delay, sensor_period,
sensor_latency, human_gain, human_delay, error_scale``), with defaults from
:func:`models.params.paper_design`.

Tick ``k`` (period ``T``), in this order:

1. every ``N`` ticks the sensor samples the tool (camera: tool position,
   closest point, tangent and signed error; encoders: joint angles); the
   fixture uses the frame ``L`` frames old: the preferred direction ``D``
   (path tangent, eq. 17; base z, eq. 12) and the error ``u`` (signed vector
   to the closest point times ``error_scale``; ``u = [0; z x n]``, eq. 16);
   before the first available frame ``u = 0`` and ``D`` is the start's;
2. the user force: perfect user ``F D``; human operator: push along the
   direction seen, corrective ``-K_h e`` from the error seen ``d_h`` ticks
   earlier, optional arm impedance, tremor and sensor noise;
3. the fixture velocity ``v = c([D_g] + c_tau <D_g>) f`` (eqs. 8, 11);
4. the command is applied ``d`` ticks later (servo delay), optionally through
   a first-order velocity loop, and integrated over the tick: the path tool
   moves by ``T v``; the RCM joints by ``T J(q)^-1 omega`` (joint-rate hold,
   forward Euler in joint space) or by the exact rotation ``exp(T omega)``.

With ``path="line"``, the perfect user or :meth:`HumanModel.canonical`, no
sensor noise and (RCM) ``joint_hold="twist"`` - all selected at once by
``canonical=True`` - the simulator is the canonical linear model of the
brief at small error: ``e[k+1] = e[k] + T v_n[k - d]`` with
``v_n = -c (1 - c_tau) F g e_m - c c_tau K_h e[k - d_h]``,
``g = k_d / (1 - k_d)``.

Batch mode
----------
``c, c_tau, k_d, force, human_gain, seed`` and ``initial_error`` may be
arrays; they broadcast to the batch shape and all members run together,
vectorised with numpy (one Python loop over the ticks, none over the batch).
Each member's random signals come from ``numpy.random.default_rng(seed)`` of
its own seed, so a member's run does not depend on the rest of the batch
(members sharing a seed share their noise: common random numbers).

Divergence
----------
A member whose error exceeds ``divergence_bound`` (default 5 mm for the path,
0.25 rad for the cone), becomes non-finite, or (RCM) nears the Euler
singularity ``|cos theta2| < 1e-3`` is stopped there: it is flagged
``diverged`` with its ``divergence_time``, its state is frozen, and its
metrics are computed up to that time (never NaN).

Performance
-----------
The path task's common configurations (the perfect user, or an operator who
sees the display without arm impedance; no velocity lag; records at camera
frames) run through a frame loop (:mod:`models.simulate.fast`): one camera frame per
pass on preallocated buffers, the law of eqs. (8), (11) as one block of
numpy calls over the frame's ticks (two frames when the sensor latency is at
least one frame), a closest-point search that repeats
:meth:`SinePath._solve`'s operations with fewer calls.  It performs the
generic tick loop's floating-point operations in the same order, so its
results are bitwise those of the generic loop (tested over delays,
latencies, frame lengths, noise, divergence and end-point stops).
:func:`benchmark_simulation` (:mod:`bench.simulation`) measures it against
the per-step scalar Python loop of the same model, in this process and split
over worker processes.  A run of one member on the straight path with the
canonical operator (with the passive arm or a :mod:`models.operators` arm
or impedance), or on the cone with the joint hold (the paper's runs of
Figs. 2-5), goes through the generic tick loop on Python floats
(:mod:`models.simulate.linescalar`, :mod:`models.simulate.conescalar`): the
same IEEE operations in the same order, bitwise the numpy loop, at a sixth
(the cone) to a twelfth (the line) of its CPU.

Modules
-------
``run``
    :func:`simulate`: checks, batch, random streams, the choice of loop.
``core``, ``rcmloop``
    The generic tick loops (the reference) of the path and of the cone.
``fast``
    The path task's frame loop, bitwise the generic one.
``line``, ``cone``
    The straight path's frame loop for the canonical operator (bitwise the
    generic one) and the canonical cone's lean loop (to rounding).
``conetick``
    The cone's per-tick geometry and law for the generic loop (bitwise).
``linescalar``, ``conescalar``
    The generic loop for one member on floats (bitwise).
``results``
    :class:`SimulationResult`, recording buffers, metrics, batch merges.
``oscillation``
    :func:`detect_oscillation`: a sustained oscillation (a limit cycle of an
    unstable design, or a forced one) in a recorded error
    (:meth:`SimulationResult.oscillation`).
``paper``
    The paper's trial runs (Tables I-II, Figs. 2-5).

The figures (:func:`plot_rcm_views`, :func:`plot_path`) live in
:mod:`analysis.plotting` and the benchmark in :mod:`bench.simulation`; both
stay importable from here (loaded on first use, so that importing the
simulator imports neither matplotlib nor the benchmark).
"""

import sys as _sys
import types as _types

from .oscillation import Oscillation, detect_oscillation
from .paper import paper_path_trials, paper_rcm_runs
from .results import SimulationResult
from .run import (CANONICAL_KEYWORDS, DIVERGENCE_BOUND, MAX_MAGNITUDE, MAX_STEP, MAX_TICKS,
                  simulate)

__all__ = [
    "simulate",
    "SimulationResult",
    "Oscillation",
    "detect_oscillation",
    "benchmark_simulation",
    "paper_path_trials",
    "paper_rcm_runs",
    "plot_rcm_views",
    "plot_path",
    "CANONICAL_KEYWORDS",
    "DIVERGENCE_BOUND",
    "MAX_TICKS",
    "MAX_MAGNITUDE",
    "MAX_STEP",
]

# public names defined outside models/ (kept importable from here), loaded on
# first use
_ELSEWHERE = {
    "benchmark_simulation": "bench.simulation",
    "plot_rcm_views": "analysis.plotting",
    "plot_path": "analysis.plotting",
}


def __getattr__(name):
    if name in _ELSEWHERE:
        import importlib

        return getattr(importlib.import_module(_ELSEWHERE[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _CallableModule(_types.ModuleType):
    """The package :mod:`models.simulate`, callable as the simulator.

    ``models/__init__`` exports the simulator as ``models.simulate``; were
    that name the function, it would hide this package, and
    ``import models.simulate.run as run`` (or ``models.simulate.run._FAST_PATH
    = False``, which the loop modules' docstrings describe) would fail with
    "cannot import name 'run' from 'simulate'".  So ``models.simulate`` is
    the package, and calling it calls :func:`simulate` with the same
    arguments (``from models import simulate; simulate("path", "perfect")``
    keeps working).
    """

    def __call__(self, *args, **kwargs):
        return self.simulate(*args, **kwargs)


_sys.modules[__name__].__class__ = _CallableModule
