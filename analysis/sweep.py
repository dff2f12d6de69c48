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

import math
import numbers
import os
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from models.params import TASKS, paper_design

__all__ = [
    "SerialExecutor",
    "chunk_slices",
    "map_chunks",
    "HumanPopulation",
    "MonteCarloResult",
    "monte_carlo_human",
    "simulate_sweep",
]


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


# ------------------------------------------------------- human population
@dataclass(frozen=True)
class HumanPopulation:
    """Ranges of the operator parameters of a Monte Carlo population.

    ``human_gain`` and ``force`` are log-uniform, ``human_delay`` uniform over
    the whole servo ticks of its range.  The paper measures none of them;
    :meth:`for_task` spans a factor of two either side of the documented
    defaults of :mod:`models.params` for the gain and the force, and the
    0.10-0.25 s range of visually guided corrections for the delay.

    Attributes
    ----------
    human_gain : (float, float)
        Corrective gain range (N/m for the path, N m/rad for the cone), > 0.
    human_delay : (float, float)
        Visuomotor delay range (s), >= 0.
    force : (float, float)
        Push force range (N for the path, N m for the cone), > 0.
    """

    human_gain: tuple
    human_delay: tuple = (0.10, 0.25)
    force: tuple = (1.0, 4.0)

    def __post_init__(self):
        for name, positive in (("human_gain", True), ("human_delay", False),
                               ("force", True)):
            rng = getattr(self, name)
            try:
                lo, hi = (float(v) for v in rng)
            except (TypeError, ValueError):
                raise ValueError(f"{name}={rng!r} must be a pair (lo, hi)") from None
            low_ok = lo > 0 if positive else lo >= 0
            if not (low_ok and math.isfinite(hi) and lo <= hi):
                bound = "0 < lo" if positive else "0 <= lo"
                raise ValueError(f"{name}={rng!r} must satisfy {bound} <= hi < inf")
            object.__setattr__(self, name, (lo, hi))

    @classmethod
    def for_task(cls, task):
        """The documented default population of ``task``.

        Examples
        --------
        >>> HumanPopulation.for_task("path")
        HumanPopulation(human_gain=(150.0, 600.0), human_delay=(0.1, 0.25), force=(1.0, 4.0))
        """
        if not (isinstance(task, str) and task in TASKS):
            from models.fixtures.registry import as_task

            as_task(task)  # a fixture: the population of its family
        d = paper_design(task, "human")
        return cls(human_gain=(0.5 * d["human_gain"], 2.0 * d["human_gain"]),
                   human_delay=(0.10, 0.25),
                   force=(0.5 * d["force"], 2.0 * d["force"]))

    def sample(self, rng, n, servo_period):
        """Draw ``n`` operators: dict of arrays ``human_gain``, ``human_delay``, ``force``.

        The delays are whole multiples of ``servo_period``.
        """
        def log_uniform(lo, hi):
            u = rng.random(n)
            return lo * (hi / lo) ** u

        gain = log_uniform(*self.human_gain)
        k_lo = math.ceil(self.human_delay[0] / servo_period - 1e-9)
        k_hi = math.floor(self.human_delay[1] / servo_period + 1e-9)
        if k_hi < k_lo:
            raise ValueError(
                f"human_delay={self.human_delay!r} s holds no whole multiple of "
                f"servo_period={servo_period:g} s")
        ticks = rng.integers(k_lo, k_hi + 1, size=n)
        force = log_uniform(*self.force)
        return {"human_gain": gain, "human_delay": ticks * servo_period, "force": force}


@dataclass(frozen=True)
class MonteCarloResult:
    """Linear stability of a sampled operator population.

    Attributes
    ----------
    task : str
    n : int
    seed : int
    k_d : float
        The fixture gain evaluated.
    population : HumanPopulation
    samples : dict of ndarray
        ``human_gain``, ``human_delay`` (s), ``force``; shape ``(n,)``.
    spectral_radius : ndarray (n,)
        Of the (lifted) closed loop, per model step; NaN unless asked for
        (``radius=True``).
    stable : ndarray of bool (n,)
        Every closed-loop pole strictly inside the unit circle: the
        certified decision (:func:`analysis.popstab.decide_stability`),
        by eigenvalues where ``certified`` is False.
    convergence_time_s : ndarray (n,)
        Time for the error to fall by 100 (s); inf where unstable; NaN
        unless ``radius=True``.
    stable_fraction : float
    stable_fraction_ci95 : (float, float)
        Wilson score interval of the stable fraction (95 %).
    fixed : dict
        The other model keywords.
    method : str
    simulation : dict or None
        Per-sample simulation metrics when requested.
    certified : ndarray of bool (n,) or None
        ``stable`` proved by the certified count; False where the samples
        took eigenvalues (NOT certified).
    n_undecided : int
        Samples the certified count did not decide (decided by eigenvalues).
    """

    task: str
    n: int
    seed: int
    k_d: float
    population: HumanPopulation
    samples: dict
    spectral_radius: np.ndarray
    stable: np.ndarray
    convergence_time_s: np.ndarray
    stable_fraction: float
    stable_fraction_ci95: tuple
    fixed: dict
    method: str
    simulation: dict | None = None
    certified: np.ndarray | None = None
    n_undecided: int = 0


def _wilson(k, n):
    """Wilson score interval (95 %) of ``k`` successes in ``n`` trials.

    :func:`scipy.stats.binomtest` ``(k, n).proportion_ci(0.95, "wilson")``
    (no continuity correction); ``(0, 1)`` for ``n = 0``.
    """
    if n == 0:
        return (0.0, 1.0)
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=0.95,
                                                 method="wilson")
    return (float(ci.low), float(ci.high))


def _mc_job(job):
    """Worker: ``fn(args)`` for a ``(fn, args)`` pair (one executor call)."""
    fn, args = job
    return fn(args)


#: Operators per canonical batch of the linear Monte Carlo part.
_MC_LINEAR_BATCH = 8192


def _mc_linear_batch(args):
    """Worker: spectral radius of one canonical batch of operators (one delay).

    The operators are laid out as a pseudo-grid (sorted by gain into
    ``~sqrt(m)`` rows, each row sorted by force) so that neighbours are
    close in parameter space, and evaluated by
    :func:`analysis.spectral.loop_spectral_radius` (``method="auto"``: the
    certified dominant root of the closed-form polynomial, Newton from the
    pseudo-grid's coarse nodes; undecided operators take the eigenvalues of
    their closed-loop matrices).  The warm starts couple the members of a
    batch at the 1e-9 level, so the batches are formed canonically.
    """
    from analysis.spectral import loop_spectral_radius

    task, fixed, d, gain, force = args
    m = gain.size
    rows = max(1, int(round(math.sqrt(m))))
    width = -(-m // rows)
    order = np.argsort(gain, kind="stable")
    pad = np.concatenate([order, np.repeat(order[-1:], rows * width - m)])
    pad = pad.reshape(rows, width)
    grid = np.take_along_axis(pad, np.argsort(force[pad], axis=1, kind="stable"), axis=1)
    r, dt = loop_spectral_radius(task, "human", method="auto", human_gain=gain[grid],
                                 force=force[grid], human_delay=float(d), **fixed)
    rho = np.empty(m)
    rho[grid.ravel()] = np.asarray(r).ravel()
    return rho, dt


def _mc_decide_batch(args):
    """Worker: certified stability of one canonical batch (one delay).

    Returns ``(stable, certified)``, see
    :func:`analysis.popstab.decide_stability`.
    """
    from analysis.popstab import decide_stability

    task, fixed, d, gain, force = args
    dec = decide_stability(task, "human", human_gain=gain, force=force,
                           human_delay=float(d), **fixed)
    return dec.stable, dec.certified


def _mc_sim_batch(args):
    """Worker: one batch of operators sharing a delay through the simulator."""
    task, fixed, d, gain, force, seeds, options = args
    return _sim_chunk((task, "human", {**fixed, **options, "human_delay": float(d)},
                       {"human_gain": gain, "force": force, "seed": seeds}))


def _fixture_executor(fixture, executor, max_workers):
    """The executor for a fixture's sweep: as given, except that a fixture
    that does not pickle (a lambda in it, a class defined in ``__main__``)
    runs on :class:`SerialExecutor` when no executor was given (the
    results do not depend on the executor)."""
    if executor is not None:
        return executor
    import pickle

    try:
        pickle.loads(pickle.dumps(fixture))
    except Exception:  # noqa: BLE001 - any failure to pickle means: in this process
        return SerialExecutor()
    return None


def monte_carlo_human(task, n, *, seed, executor=None, chunk=2000, k_d=None,
                      population=None, max_workers=None, simulate=False,
                      sim_options=None, sim_batch=64, progress=None, radius=False,
                      **fixed):
    """Stable fraction of a Monte Carlo population of human operators.

    Samples ``n`` operators (gain, delay, force) from ``population`` with
    ``numpy.random.default_rng(seed)`` in this process, groups them by delay
    (it fixes the model structure) into canonical batches (index order, at
    most ``_MC_LINEAR_BATCH`` = 8192 each) and decides the stability of the
    linearised closed loop of each on ``executor``: a certified count of the
    zeros of the closed-form characteristic polynomial inside the unit
    circle (:func:`analysis.popstab.decide_stability`; operators it cannot
    decide by the eigenvalues of their closed-loop matrices, counted in
    ``n_undecided``).  With ``radius=True`` also the spectral radius,
    certified to ``1e-9 max(1, rho)``
    (:func:`analysis.spectral.loop_spectral_radius`, ``method="auto"``),
    and the convergence times.  The result is identical for any executor
    and chunk size.

    Parameters
    ----------
    task : {"rcm", "path"}
    n : int
        Population size, >= 1.
    seed : int
        Seed of :func:`numpy.random.default_rng`.
    executor : object, optional
        ``concurrent.futures``-style executor (see :func:`map_chunks`);
        default a local process pool.
    chunk : int, optional
        Validated (>= 1) and otherwise unused: the linear batches are
        canonical (by delay, see above), the simulations' are ``sim_batch``;
        kept so that existing calls run unchanged.
    k_d : float, optional
        Fixture gain; default the paper's cooperative 0.08.
    population : HumanPopulation, optional
        Default :meth:`HumanPopulation.for_task`.
    max_workers : int, optional
        Workers of the default process pool.
    simulate : bool, optional
        Also run each operator through :func:`models.simulate.simulate`
        (batched per chunk and delay; member ``i`` uses its own seed, drawn
        from the same generator after the parameters) and return its metrics
        in ``result.simulation``.
    sim_options : dict, optional
        Extra keywords of :func:`models.simulate.simulate` (``duration``,
        ``initial_error``, ``canonical``, ...).
    sim_batch : int, optional
        Operators per simulator batch.  The batches are formed canonically
        (by delay, then in index order), independently of ``chunk`` and of
        the executor: the simulator's vectorised iterations couple the
        members of a batch at the rounding level (~1e-15 relative), so a
        fixed batching is what makes the metrics reproducible bit for bit.
    progress : bool or None, optional
        A tqdm bar on stderr over the finished batches; None (default) shows
        it only when stderr is a terminal.  It does not change the result.
    radius : bool, optional
        Also compute ``spectral_radius`` and ``convergence_time_s`` (NaN
        otherwise); about 300 times slower than the decision alone.
    **fixed
        Other keywords of :func:`symbolic.closed_loop` (not ``human_gain``,
        ``human_delay`` or ``force``, which are sampled); defaults from
        :func:`models.params.paper_design` ``(task, "human")``.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ValueError
        Bad ``n``, ``chunk``, ``seed`` or model values.
    TypeError
        Unknown keywords, or a sampled keyword given as fixed.
    """
    from analysis.gainmap import convergence_time
    from analysis.spectral import _KEYWORDS

    if not (isinstance(task, str) and task in TASKS):
        from models.fixtures.registry import as_task, task_label

        task = as_task(task)  # a fixture (or its name), else ValueError
        if simulate:
            raise ValueError(
                f"simulate=True runs models.simulate (the paper's two tasks); for "
                f"task={task_label(task)!r} ({task!r}) the simulator is "
                "models.fixtures.simulate_fixture (allowed: simulate=False)")
        executor = _fixture_executor(task, executor, max_workers)
        if isinstance(executor, SerialExecutor):
            max_workers = None
    n = _positive_int(n, "n")
    chunk = _positive_int(chunk, "chunk")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral) \
            or seed < 0:
        raise ValueError(f"seed={seed!r} must be an integer >= 0")
    sampled = ("human_gain", "human_delay", "force")
    for key in fixed:
        if key in sampled:
            raise TypeError(f"{key!r} is sampled from the population; do not fix it")
        if key not in _KEYWORDS:
            raise TypeError(f"monte_carlo_human() got an unexpected keyword argument "
                            f"{key!r}")
    if population is None:
        population = HumanPopulation.for_task(task)
    elif not isinstance(population, HumanPopulation):
        raise TypeError(f"population={population!r} must be a HumanPopulation")
    design = paper_design(task, "human", k_d=k_d)
    design.update(fixed)
    for key in sampled:
        design.pop(key)
    rng = np.random.default_rng(int(seed))
    samples = population.sample(rng, n, design["servo_period"])
    sim_seeds = rng.integers(0, 2**31 - 1, size=n)  # drawn always: same samples
    if sim_options is not None and not isinstance(sim_options, dict):
        raise TypeError(f"sim_options={sim_options!r} must be a dict")
    sim_options = dict(sim_options or {})
    for key in ("human_gain", "human_delay", "force", "seed", "progress"):
        if key in sim_options:
            raise TypeError(f"sim_options may not set {key!r}")
    # the linear part in canonical batches: by delay, then in index order
    # (at most _MC_LINEAR_BATCH each), independent of chunk and executor
    lin_jobs, lin_where = [], []
    for d in np.unique(samples["human_delay"]):
        idx = np.flatnonzero(samples["human_delay"] == d)
        for sl in chunk_slices(idx.size, _MC_LINEAR_BATCH):
            sel = idx[sl]
            lin_jobs.append((task, design, float(d), samples["human_gain"][sel],
                             samples["force"][sel]))
            lin_where.append(sel)
    if not isinstance(radius, (bool, np.bool_)):
        raise ValueError(f"radius={radius!r} must be True or False")
    progress = _progress_flag(progress)
    jobs = [(_mc_decide_batch, job) for job in lin_jobs]
    if radius:
        jobs += [(_mc_linear_batch, job) for job in lin_jobs]
    lin = map_chunks(_mc_job, jobs, executor=executor, max_workers=max_workers,
                     progress=progress, desc="Monte Carlo (linear)")
    simulation = None
    if simulate:
        sim_batch = _positive_int(sim_batch, "sim_batch")
        jobs, where = [], []
        delay = samples["human_delay"]
        for d in np.unique(delay):
            idx = np.flatnonzero(delay == d)
            for sl in chunk_slices(idx.size, sim_batch):
                sel = idx[sl]
                jobs.append((task, design, float(d), samples["human_gain"][sel],
                             samples["force"][sel], sim_seeds[sel], sim_options))
                where.append(sel)
        sims = map_chunks(_mc_sim_batch, jobs, executor=executor,
                          max_workers=max_workers, progress=progress,
                          desc="Monte Carlo (simulations)")
        simulation = {k: np.empty(n, dtype=v.dtype) for k, v in sims[0].items()}
        for sel, res in zip(where, sims):
            for k, v in res.items():
                simulation[k][sel] = v
    stable = np.empty(n, dtype=bool)
    certified = np.empty(n, dtype=bool)
    for sel, (st, ok) in zip(lin_where, lin[:len(lin_jobs)]):
        stable[sel] = st
        certified[sel] = ok
    rho = np.full(n, np.nan)
    conv = np.full(n, np.nan)
    if radius:
        step = np.empty(n)
        for sel, (r, dt) in zip(lin_where, lin[len(lin_jobs):]):
            rho[sel] = r
            step[sel] = dt
        conv = convergence_time(rho, step)
        # the decision is the certified one; the radius (to 1e-9) agrees
        # with it except within that tolerance of 1
        conv[~stable] = np.inf
    k = int(stable.sum())
    n_und = int(n - np.count_nonzero(certified))
    return MonteCarloResult(
        task=task, n=n, seed=int(seed), k_d=float(design["k_d"]), population=population,
        samples=samples, spectral_radius=rho, stable=stable,
        convergence_time_s=conv, stable_fraction=k / n,
        stable_fraction_ci95=_wilson(k, n), fixed=design,
        method="stability of the linearised (lifted) closed loop: certified count of "
               "the zeros of the closed-form characteristic polynomial inside the "
               "unit circle (analysis.popstab)"
               + (f"; {n_und} of {n} operators undecided by it, by eigenvalues of "
                  f"their closed-loop matrices (NOT certified)" if n_und else
                  "; every operator certified")
               + ("; spectral radius: certified dominant root (analysis.spectral, "
                  "tolerance 1e-9 max(1, rho); undecided operators by eigenvalues)"
                  if radius else "; spectral radius not computed (radius=False)")
               + "; canonical batches by delay"
               + ("; simulations by models.simulate.simulate, batched per chunk and "
                  "delay, one seed per operator" if simulate else ""),
        simulation=simulation, certified=certified, n_undecided=n_und,
    )
