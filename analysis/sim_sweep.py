r"""Batched simulations over a list of designs: :func:`simulate_sweep`.

The designs are grouped into batches and the batches handed to any executor
(:mod:`analysis.sweep`).
"""

from __future__ import annotations

import math

import numpy as np

from models.params import TASKS

from .chunks import _positive_int, chunk_slices, map_chunks
from .chunks import SerialExecutor  # noqa: F401 (simulate_sweep's example uses it)


# ------------------------------------------------------------ simulations
#: Keywords of :func:`models.simulate.simulate` that may be batch arrays.
_SIM_BATCH = ("c", "c_tau", "k_d", "force", "human_gain", "seed", "initial_error")


def _sim_chunk(args):
    """Worker: one batched :func:`models.simulate.simulate` call.

    Returns the metrics, ``diverged`` and ``divergence_time`` as 1-d arrays.
    Each member's noise comes from its own seed, so a member does not depend
    on the rest of its chunk.
    """
    from models.simulate import simulate

    task, user, scalars, arrays = args
    r = simulate(task, user, progress=False, **scalars, **arrays)
    out = {k: np.asarray(v).reshape(-1) for k, v in r.metrics.items()}
    out["diverged"] = np.asarray(r.diverged).reshape(-1)
    out["divergence_time"] = np.asarray(r.divergence_time).reshape(-1)
    return out


def _fixture_chunk(args):
    """Worker: one :func:`models.fixtures.simulate_fixture` run per member.

    Metrics of the error norm ``|e|`` over the ``m`` components at the
    camera frames, as :class:`models.simulate.SimulationResult`'s:
    ``mean_error``, ``rms_error``, ``max_error``, ``final_error``,
    ``execution_time`` (the run time up to divergence, s), ``growth`` (the
    largest ``|e|`` over the last quarter over ``|initial_error|``, or over
    the largest ``|e|`` of the first quarter when it is 0; along a curved
    reference the steady offset counts in ``|e|``, so a small initial error
    "grows" to it: compare ranges, as
    :func:`analysis.fixture_stability.validate_fixture_boundary`, there).
    """
    from models.fixtures import simulate_fixture

    fixture, user, scalars, arrays = args
    size = len(next(iter(arrays.values()))) if arrays else 1
    keys = ("mean_error", "rms_error", "max_error", "final_error", "execution_time",
            "growth", "diverged", "divergence_time")
    out = {k: np.empty(size, dtype=bool if k == "diverged" else float) for k in keys}
    for i in range(size):
        kw = dict(scalars)
        kw.update({k: float(a[i]) for k, a in arrays.items()})
        e0 = float(kw.pop("initial_error", 0.0))
        r = simulate_fixture(fixture, user=user, initial_error=[e0] * fixture.m, **kw)
        e = np.sqrt(np.sum(np.asarray(r.error, dtype=float) ** 2, axis=1))
        n = e.size
        late = float(e[math.floor(0.75 * (n - 1)):].max())
        early = float(e[:max(math.ceil(0.25 * (n - 1)), 0) + 1].max())
        ref = max(abs(e0) * math.sqrt(fixture.m) if e0 else early, 1e-15)
        vals = dict(mean_error=float(e.mean()), rms_error=float(np.sqrt(np.mean(e * e))),
                    max_error=float(e.max()), final_error=float(e[-1]),
                    execution_time=float(min(r.divergence_time, r.time[-1])),
                    growth=late / ref, diverged=bool(r.diverged),
                    divergence_time=float(r.divergence_time))
        for k in keys:
            out[k][i] = vals[k]
    return out


def _concat(results, shape):
    keys = results[0].keys()
    return {k: np.concatenate([r[k] for r in results]).reshape(shape) for k in keys}


def simulate_sweep(task, user, *, executor=None, chunk=256, max_workers=None, **kwargs):
    """Batched simulations over a grid, in chunks on an executor.

    The batch keywords of :func:`models.simulate.simulate` (``c``,
    ``c_tau``, ``k_d``, ``force``, ``human_gain``, ``seed``,
    ``initial_error``) may be arrays; they are broadcast to one grid,
    flattened, cut into chunks of ``chunk`` members and each chunk runs as
    one vectorised :func:`~models.simulate.simulate` batch on ``executor``.
    Every other keyword (timing, geometry, duration, ...) is passed as is.
    Members draw their noise from their own seed.  For a given ``chunk`` the
    result is the same bit for bit on any executor; another ``chunk``
    changes it only at the rounding level (~1e-15 relative: the simulator's
    vectorised iterations couple the members of a batch at that level).

    A fixture (an instance, a built-in name or ``"module:attribute"``) runs
    :func:`models.fixtures.simulate_fixture` member by member inside each
    chunk (the batch keywords ``c``, ``c_tau``, ``k_d``, ``force``,
    ``human_gain`` and ``initial_error``, applied to every error component;
    no ``seed``: that simulator has no noise), with the metrics of the error
    norm over the components (:func:`_fixture_chunk`).

    Parameters
    ----------
    task, user : str or models.fixtures.Fixture
    executor : object, optional
        See :func:`map_chunks`; default a local process pool.
    chunk : int, optional
        Members per simulate call.
    max_workers : int, optional
        Workers of the default pool.
    **kwargs
        Keywords of :func:`models.simulate.simulate` (``progress`` excluded).

    Returns
    -------
    dict of ndarray
        The metrics of :class:`models.simulate.SimulationResult` (``rms_error``,
        ``max_error``, ...), ``diverged`` and ``divergence_time`` (s), each of
        the broadcast grid shape.

    Examples
    --------
    >>> import numpy as np
    >>> out = simulate_sweep("path", "perfect", k_d=np.array([0.05, 0.3]),
    ...                      initial_error=1e-4, duration=2.0, canonical=True,
    ...                      executor=SerialExecutor())
    >>> (out["growth"] > 1).tolist()   # the path's stable k_d ends at 0.19
    [False, True]
    """
    worker = _sim_chunk
    if not (isinstance(task, str) and task in TASKS):
        from models.fixtures.registry import as_task

        task = as_task(task)  # a fixture (or its name), else ValueError
        worker = _fixture_chunk
        if "seed" in kwargs:
            raise TypeError("seed is not accepted with a fixture (the generic fixture "
                            "simulator has no noise)")
    chunk = _positive_int(chunk, "chunk")
    if "progress" in kwargs:
        raise TypeError("progress is not accepted by simulate_sweep (chunks run remotely)")
    arrays = {k: np.asarray(kwargs.pop(k)) for k in _SIM_BATCH if k in kwargs}
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError:
        shapes = ", ".join(f"{k} {a.shape}" for k, a in arrays.items())
        raise ValueError(f"batch arrays do not broadcast: {shapes}") from None
    size = int(np.prod(shape))
    flat = {k: np.broadcast_to(a, shape).reshape(-1) for k, a in arrays.items()}
    chunks = [(task, user, kwargs, {k: a[sl] for k, a in flat.items()})
              for sl in chunk_slices(size, chunk)]
    if not chunks:
        raise ValueError("the batch is empty (an array keyword has size 0)")
    results = map_chunks(worker, chunks, executor=executor, max_workers=max_workers)
    return _concat(results, shape)
