"""Tests of analysis/sweep.py: executors, chunking, Monte Carlo populations.

References: the order and content of plain Python results for the executor
plumbing; python-control poles of ``symbolic.closed_loop`` (an independent
per-point path) for the Monte Carlo spectral radii; a serial run for the
process pool and dask runs (determinism must be exact, bit for bit).
"""

import math
import operator
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

from analysis.sweep import (
    HumanPopulation,
    SerialExecutor,
    chunk_slices,
    map_chunks,
    monte_carlo_human,
    simulate_sweep,
)
from models.params import SERVO_PERIOD, paper_design


def _square_sum(xs):  # module level: picklable for the process pool
    return sum(x * x for x in xs)


# ---------------------------------------------------------------- plumbing
def test_chunk_slices_cover_the_range_once():
    for n, c in [(0, 3), (1, 1), (10, 3), (9, 3), (5, 100)]:
        idx = np.concatenate([np.arange(n)[s] for s in chunk_slices(n, c)] or [[]])
        np.testing.assert_array_equal(idx, np.arange(n))
        assert all(s.stop - s.start <= c for s in chunk_slices(n, c))
    with pytest.raises(ValueError, match="chunk=0"):
        chunk_slices(3, 0)


@pytest.mark.parametrize("make", [SerialExecutor, lambda: ThreadPoolExecutor(2)])
def test_map_chunks_keeps_order(make):
    chunks = [[1, 2], [3], [4, 5, 6], []]
    with make() as ex:
        assert map_chunks(_square_sum, chunks, executor=ex) == [5, 9, 77, 0]


def test_map_chunks_default_process_pool():
    assert map_chunks(_square_sum, [[1, 2], [3]], max_workers=2) == [5, 9]
    assert map_chunks(_square_sum, []) == []


def test_map_chunks_rejects_bad_executors():
    with pytest.raises(TypeError, match="no submit"):
        map_chunks(_square_sum, [[1]], executor=object())
    with pytest.raises(TypeError, match="max_workers"):
        map_chunks(_square_sum, [[1]], executor=SerialExecutor(), max_workers=2)


def test_serial_executor_reraises_from_result():
    fut = SerialExecutor().submit(operator.truediv, 1, 0)
    with pytest.raises(ZeroDivisionError):
        fut.result()


# -------------------------------------------------------------- population
def test_default_population_spans_factor_two_of_paper_defaults():
    for task in ("rcm", "path"):
        d = paper_design(task, "human")
        pop = HumanPopulation.for_task(task)
        assert pop.human_gain == (0.5 * d["human_gain"], 2 * d["human_gain"])
        assert pop.force == (0.5 * d["force"], 2 * d["force"])
        assert pop.human_delay == (0.10, 0.25)


def test_samples_lie_in_range_and_delays_are_whole_ticks():
    pop = HumanPopulation.for_task("path")
    s = pop.sample(np.random.default_rng(0), 5000, SERVO_PERIOD)
    assert np.all((s["human_gain"] >= 150) & (s["human_gain"] <= 600))
    assert np.all((s["force"] >= 1.0) & (s["force"] <= 4.0))
    ticks = s["human_delay"] / SERVO_PERIOD
    np.testing.assert_allclose(ticks, np.rint(ticks), atol=1e-9)
    assert ticks.min() == 30 and ticks.max() == 75  # 0.10 s .. 0.25 s at 300 Hz
    # log-uniform: log(gain) has mean at the log-midpoint (log 300), 4-sigma band
    sd = math.log(4) / math.sqrt(12) / math.sqrt(5000)
    assert abs(np.log(s["human_gain"]).mean() - math.log(300)) < 4 * sd


@pytest.mark.parametrize("kwargs,match", [
    (dict(human_gain=(0.0, 1.0)), "human_gain"),
    (dict(human_gain=(1.0, 2.0), human_delay=(-0.1, 0.2)), "human_delay"),
    (dict(human_gain=(1.0, 2.0), force=(3.0, 1.0)), "force"),
    (dict(human_gain=1.0), "pair"),
])
def test_population_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HumanPopulation(**kwargs)


# ------------------------------------------------------------- Monte Carlo
@pytest.fixture(scope="module")
def serial_path():
    return monte_carlo_human("path", 120, seed=11, executor=SerialExecutor(), chunk=120,
                             k_d=0.3, radius=True)


@pytest.mark.slow
def test_monte_carlo_identical_on_process_pool(serial_path):
    with ProcessPoolExecutor(2) as ex:
        pooled = monte_carlo_human("path", 120, seed=11, executor=ex, chunk=17, k_d=0.3,
                                   radius=True)
    for key in serial_path.samples:
        np.testing.assert_array_equal(pooled.samples[key], serial_path.samples[key])
    np.testing.assert_array_equal(pooled.spectral_radius, serial_path.spectral_radius)
    np.testing.assert_array_equal(pooled.stable, serial_path.stable)


@pytest.mark.slow
def test_monte_carlo_on_dask_local_cluster(serial_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = monte_carlo_human("path", 120, seed=11, executor=client.get_executor(),
                                chunk=40, k_d=0.3, radius=True)
    np.testing.assert_array_equal(res.spectral_radius, serial_path.spectral_radius)
    np.testing.assert_array_equal(res.stable, serial_path.stable)


def test_monte_carlo_matches_python_control_poles(serial_path):
    from symbolic import closed_loop

    mc = serial_path
    for i in (0, 57, 119):
        p = dict(mc.fixed)
        p.update({k: float(v[i]) for k, v in mc.samples.items()})
        poles = closed_loop("path", "human", **p).poles()
        assert mc.spectral_radius[i] == pytest.approx(np.abs(poles).max(), abs=1e-9)


def test_monte_carlo_fraction_and_interval(serial_path):
    mc = serial_path
    # k_d = 0.3 at F up to 4 N exceeds the stable k_d of the path (~0.19 at
    # 2 N, falling with force): the population must be split.
    assert 0 < mc.stable.sum() < mc.n
    assert mc.stable_fraction == mc.stable.mean()
    lo, hi = mc.stable_fraction_ci95
    assert lo < mc.stable_fraction < hi
    assert np.all(np.isinf(mc.convergence_time_s[~mc.stable]))
    assert np.all(np.isfinite(mc.convergence_time_s[mc.stable]))


def test_monte_carlo_seed_controls_the_samples():
    a = monte_carlo_human("rcm", 8, seed=1, executor=SerialExecutor(), radius=True)
    b = monte_carlo_human("rcm", 8, seed=1, executor=SerialExecutor(), chunk=3,
                          radius=True)
    c = monte_carlo_human("rcm", 8, seed=2, executor=SerialExecutor())
    np.testing.assert_array_equal(a.spectral_radius, b.spectral_radius)
    np.testing.assert_array_equal(a.stable, b.stable)
    assert not np.array_equal(a.samples["human_gain"], c.samples["human_gain"])


@pytest.mark.parametrize("kwargs,exc,match", [
    (dict(n=0), ValueError, "n=0"),
    (dict(n=5, chunk=0), ValueError, "chunk=0"),
    (dict(n=5, seed=-1), ValueError, "seed=-1"),
    (dict(n=5, force=2.0), TypeError, "'force' is sampled"),
    (dict(n=5, kd=0.1), TypeError, "'kd'"),
    (dict(n=5, population=(1, 2)), TypeError, "HumanPopulation"),
    (dict(n=5, radius="yes"), ValueError, "radius='yes' must be True or False"),
])
def test_monte_carlo_bad_arguments(kwargs, exc, match):
    kwargs.setdefault("seed", 0)
    with pytest.raises(exc, match=match):
        monte_carlo_human("path", executor=SerialExecutor(), **kwargs)


# ------------------------------------------------------------- simulations
def test_simulate_sweep_matches_linear_stability_and_pool():
    # canonical=True: the simulator is the canonical linear model at small
    # error, so growth over 2 s must follow the exact stable k_d set of the
    # path (0 < k_d < 0.1917, perfect user): an independent check.
    from analysis.stability import stable_kd_intervals

    (lo, hi), = stable_kd_intervals("path", "perfect").intervals
    kd = np.array([0.05, 0.12, hi - 0.03, hi + 0.03, 0.3])
    kw = dict(k_d=kd, initial_error=1e-5, duration=2.0, canonical=True)
    serial = simulate_sweep("path", "perfect", executor=SerialExecutor(), chunk=2, **kw)
    np.testing.assert_array_equal(serial["growth"] > 1, kd > hi)
    with ProcessPoolExecutor(2) as ex:
        pooled = simulate_sweep("path", "perfect", executor=ex, chunk=2, **kw)
    for key in serial:
        np.testing.assert_array_equal(pooled[key], serial[key])
    assert serial["growth"].shape == kd.shape


def test_simulate_sweep_broadcasts_to_a_grid():
    out = simulate_sweep("rcm", "perfect", executor=SerialExecutor(), chunk=4,
                         k_d=np.array([[0.3], [0.6]]), force=np.array([0.1, 0.2, 0.3]),
                         duration=0.2, initial_error=0.01)
    assert out["rms_error"].shape == (2, 3)
    with pytest.raises(TypeError, match="progress"):
        simulate_sweep("rcm", "perfect", progress=False)
    with pytest.raises(ValueError, match="broadcast"):
        simulate_sweep("rcm", "perfect", k_d=np.ones(2) * 0.5, force=np.ones(3) * 0.2)


@pytest.mark.slow
def test_monte_carlo_simulation_metrics_reproducible_on_pool():
    opts = dict(duration=2.0, initial_error=1e-5, canonical=True)
    a = monte_carlo_human("path", 20, seed=5, k_d=0.3, executor=SerialExecutor(),
                          simulate=True, sim_batch=6, sim_options=opts, radius=True)
    with ProcessPoolExecutor(2) as ex:
        b = monte_carlo_human("path", 20, seed=5, k_d=0.3, executor=ex, chunk=7,
                              simulate=True, sim_batch=6, sim_options=opts)
    for key in a.simulation:
        np.testing.assert_array_equal(a.simulation[key], b.simulation[key])
    # the samples are the same with or without simulation
    c = monte_carlo_human("path", 20, seed=5, k_d=0.3, executor=SerialExecutor(),
                          radius=True)
    np.testing.assert_array_equal(c.spectral_radius, a.spectral_radius)
    # simulated growth follows the linear verdict where it is clear-cut
    clear = np.abs(a.spectral_radius - 1) > 0.05
    assert clear.sum() >= 10
    np.testing.assert_array_equal((a.simulation["growth"] > 1)[clear], ~a.stable[clear])


def test_monte_carlo_sim_options_validated():
    with pytest.raises(TypeError, match="'seed'"):
        monte_carlo_human("path", 4, seed=0, executor=SerialExecutor(), simulate=True,
                          sim_options={"seed": 3})


@pytest.mark.parametrize("k, n, lo, hi", [
    # Newcombe (1998), Stat. Med. 17:857-872, Table I, method 3 (Wilson
    # score without continuity correction), to the table's 4 decimals
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0, 0.1611),
    (1, 29, 0.0061, 0.1718),
])
def test_stable_fraction_interval_is_wilson(k, n, lo, hi):
    """The interval comes from scipy.stats.binomtest (issue 10: it replaced
    a hand-written formula); the reference is the published table."""
    from analysis.sweep import _wilson

    got = _wilson(k, n)
    assert got == pytest.approx((lo, hi), abs=5e-5)
    assert _wilson(0, 0) == (0.0, 1.0)


@pytest.mark.slow
def test_monte_carlo_progress_bar_on_stderr_does_not_change_the_result(capsys):
    """Issue 10 (silent long runs): progress=True draws a tqdm bar over the
    batches on stderr; the numbers equal those of a run without it."""
    a = monte_carlo_human("path", 64, seed=3, executor=SerialExecutor(), progress=False,
                          radius=True)
    capsys.readouterr()
    b = monte_carlo_human("path", 64, seed=3, executor=SerialExecutor(), progress=True,
                          radius=True)
    err = capsys.readouterr().err
    assert "Monte Carlo (linear)" in err
    assert np.array_equal(a.spectral_radius, b.spectral_radius)
    assert np.array_equal(a.stable, b.stable)
    assert a.stable_fraction == b.stable_fraction
    with pytest.raises(ValueError, match="progress='yes' must be True, False or None"):
        monte_carlo_human("path", 4, seed=3, executor=SerialExecutor(), progress="yes")
