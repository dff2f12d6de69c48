"""Sweeps that scale out: chunks evaluated on any executor.

A large sweep (a gain map over a fine grid, a Monte Carlo population of
human operators, batched simulations) is cut into chunks; each chunk is a
picklable call evaluated *batched* (numpy over the chunk, never one
python-control object per point), and the chunks are handed to a
:mod:`concurrent.futures`-style executor:

* ``executor=None`` (the default) runs a local
  :class:`~concurrent.futures.ProcessPoolExecutor` with one worker per core,
  created and shut down by the call;
* any object with ``submit(fn, *args)`` returning a future with
  ``.result()`` works: a :class:`~concurrent.futures.ThreadPoolExecutor`,
  :class:`SerialExecutor` (in-process, no pickling; for debugging and small
  runs), or a dask cluster through ``dask.distributed.Client(...)
  .get_executor()`` (install the optional extra, ``pip install -e
  '.[dask]'``).

Results never depend on the executor: random samples are drawn once, in
the calling process, from ``numpy.random.default_rng(seed)`` before the
population is cut into chunks, the linear analysis evaluates every point
independently of the others in its chunk (eigenvalues matrix by matrix), and
simulations run in batches formed canonically from the samples, so a serial
run, a process pool and a cluster return identical arrays.

Modules
-------
``analysis.chunks``
    :func:`map_chunks`, :class:`SerialExecutor`, :func:`chunk_slices`: chunks
    on an executor.
``analysis.sim_sweep``
    :func:`simulate_sweep`: batched simulations over a list of designs.
``analysis.monte_carlo``
    :func:`monte_carlo_human`, :class:`HumanPopulation`,
    :class:`MonteCarloResult`: the Monte Carlo population of operators.

Examples
--------
A Monte Carlo population of operators on the cooperative path task, linear
analysis only, evaluated in-process:

>>> from analysis.sweep import SerialExecutor, monte_carlo_human
>>> mc = monte_carlo_human("path", 200, seed=1, executor=SerialExecutor())
>>> mc.n, mc.stable.shape, 0.0 <= mc.stable_fraction <= 1.0
(200, (200,), True)

On a dask cluster the same call takes the cluster's executor (not run
here)::

    from dask.distributed import Client
    with Client("tcp://scheduler:8786") as client:
        mc = monte_carlo_human("path", 10**6, seed=1,
                               executor=client.get_executor(), chunk=20000)

The generic building block is :func:`map_chunks`:

>>> from concurrent.futures import ThreadPoolExecutor
>>> with ThreadPoolExecutor(2) as ex:
...     map_chunks(sum, [[1, 2], [3, 4], [5]], executor=ex)
[3, 7, 5]
"""

from __future__ import annotations

# the private name is imported from here by the tests
from .chunks import SerialExecutor, chunk_slices, map_chunks
from .monte_carlo import HumanPopulation, MonteCarloResult, _wilson, monte_carlo_human  # noqa: F401
from .sim_sweep import simulate_sweep

__all__ = [
    "SerialExecutor",
    "chunk_slices",
    "map_chunks",
    "HumanPopulation",
    "MonteCarloResult",
    "monte_carlo_human",
    "simulate_sweep",
]
