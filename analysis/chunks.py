r"""Chunks evaluated on any executor: :func:`map_chunks`.

The executors a sweep runs on (a local process pool, :class:`SerialExecutor`,
any ``submit``/``result`` executor such as dask's), described in
:mod:`analysis.sweep`.
"""

from __future__ import annotations

import numbers
import os
from concurrent.futures import Future, ProcessPoolExecutor

import numpy as np


# --------------------------------------------------------------- executors
class SerialExecutor:
    """In-process executor with the ``concurrent.futures`` interface.

    ``submit`` runs the call at once and returns a completed
    :class:`~concurrent.futures.Future`; exceptions are stored in the future
    and re-raised by ``.result()``, as with a real pool.

    Examples
    --------
    >>> SerialExecutor().submit(pow, 2, 10).result()
    1024
    """

    def submit(self, fn, /, *args, **kwargs):
        """Run ``fn(*args, **kwargs)`` now; return its completed future."""
        fut = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - stored, re-raised by result()
            fut.set_exception(exc)
        return fut

    def map(self, fn, *iterables):
        """Lazy ``map(fn, *iterables)``, like ``Executor.map``."""
        return map(fn, *iterables)

    def shutdown(self, wait=True, **kwargs):
        """Nothing to shut down."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()
        return False


def _positive_int(value, name):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}={value!r} must be a positive integer")
    if value < 1:
        raise ValueError(f"{name}={value!r} is outside [1, inf)")
    return int(value)


def chunk_slices(n, chunk):
    """Slices cutting ``range(n)`` into pieces of at most ``chunk``.

    Parameters
    ----------
    n : int
        Number of items, >= 0.
    chunk : int
        Largest piece, >= 1.

    Returns
    -------
    list of slice

    Examples
    --------
    >>> chunk_slices(5, 2)
    [slice(0, 2, None), slice(2, 4, None), slice(4, 5, None)]
    """
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral) or n < 0:
        raise ValueError(f"n={n!r} must be an integer in [0, inf)")
    chunk = _positive_int(chunk, "chunk")
    return [slice(i, min(i + chunk, n)) for i in range(0, int(n), chunk)]


def _collect(futures, progress, desc):
    """Results of ``futures`` in order, with a tqdm bar on stderr if asked."""
    if not progress:
        return [f.result() for f in futures]
    import sys

    from tqdm import tqdm

    out = []
    with tqdm(total=len(futures), desc=desc, unit="chunk", file=sys.stderr,
              leave=False) as bar:
        for f in futures:
            out.append(f.result())
            bar.update(1)
    return out


def _progress_flag(progress):
    """``progress`` as a bool: None means "stderr is a terminal"."""
    import sys

    if progress is None:
        return bool(getattr(sys.stderr, "isatty", lambda: False)())
    if not isinstance(progress, (bool, np.bool_)):
        raise ValueError(f"progress={progress!r} must be True, False or None (auto)")
    return bool(progress)


def map_chunks(func, chunks, *, executor=None, max_workers=None, progress=False,
               desc=None):
    """Evaluate ``func(chunk)`` for every chunk on an executor, in order.

    Parameters
    ----------
    func : callable
        Called once per chunk; must be picklable (a module-level function)
        for a process pool or a cluster.
    chunks : iterable
        The arguments, one per call.
    executor : object, optional
        Anything with ``submit(fn, *args)`` returning a future with
        ``.result()``.  Default: a :class:`ProcessPoolExecutor` with
        ``max_workers`` workers, created and shut down here.
    max_workers : int, optional
        Workers of the default pool (default ``os.cpu_count()``); only with
        ``executor=None``.
    progress : bool or None, optional
        A tqdm bar on stderr over the finished chunks (None: only when stderr
        is a terminal); default off.
    desc : str, optional
        The bar's label.

    Returns
    -------
    list
        ``[func(c) for c in chunks]``, in the order of ``chunks``.

    Raises
    ------
    TypeError
        If ``executor`` has no ``submit`` method, or ``max_workers`` is given
        with an executor.

    Examples
    --------
    >>> map_chunks(len, ["ab", "c"], executor=SerialExecutor())
    [2, 1]
    """
    chunks = list(chunks)
    progress = _progress_flag(progress)
    if executor is None:
        if max_workers is None:
            workers = os.cpu_count() or 1
        else:
            workers = _positive_int(max_workers, "max_workers")
        workers = max(1, min(workers, len(chunks)))
        if not chunks:
            return []
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(func, c) for c in chunks]
            return _collect(futures, progress, desc)
    if max_workers is not None:
        raise TypeError("max_workers is only accepted with executor=None")
    if not callable(getattr(executor, "submit", None)):
        raise TypeError(
            f"executor={executor!r} has no submit() method; pass a "
            f"concurrent.futures executor, SerialExecutor() or "
            f"dask.distributed.Client.get_executor()"
        )
    futures = [executor.submit(func, c) for c in chunks]
    return _collect(futures, progress, desc)
