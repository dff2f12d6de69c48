r"""A Monte Carlo population of human operators: :func:`monte_carlo_human`.

The population is drawn in the calling process and cut into chunks for any
executor (:mod:`analysis.sweep`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from models.params import TASKS, paper_design

from .chunks import SerialExecutor, _positive_int, _progress_flag, chunk_slices, map_chunks
from .sim_sweep import _sim_chunk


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
                  "delay, one seed per operator" if simulate else "")
               + _frozen(task),
        simulation=simulation, certified=certified, n_undecided=n_und,
    )


def _frozen(task):
    """The frozen model's caveat for a curve whose linearisation varies along
    its reference (:func:`symbolic.fixture_derive.frozen_note`), or ``""``."""
    from models.fixtures.registry import as_task

    fx = as_task(task)
    if isinstance(fx, str):
        return ""
    from symbolic.fixture_derive import frozen_note

    text = frozen_note(fx)
    return f"; {text}" if text else ""
