"""The simulator's benchmark: a batch of path runs, in one process and split
over worker processes, against a per-step scalar Python loop of the same
model (:func:`_scalar_path_reference`, also the tests' reference loop)."""

from __future__ import annotations

import math
import numbers
import time as _time

import numpy as np

from models.params import PIXEL_AREA, paper_design
from models.simulate.core import _TOL_FACTOR
from models.simulate.results import _merge_batches, _results_equal
from models.simulate.run import CANONICAL_KEYWORDS, _scalar_time, simulate
from models.tasks import SinePath
from models.users import HumanModel, _HumanSignals

__all__ = ["benchmark_simulation"]


# --------------------------------------------------------------------------
# benchmark: the batch against a per-step scalar Python loop
# --------------------------------------------------------------------------
def _scalar_closest(geom, px, py, x1, tol):
    """Scalar twin of SinePath._solve (the monotone case, the same
    operations; falls back to the vectorised search otherwise)."""
    A, k = geom.amplitude, geom.wavenumber
    s1 = math.sin(k * x1)
    dy1 = A * s1 - py
    dx1 = x1 - px
    r1 = math.sqrt(dx1 * dx1 + dy1 * dy1)
    c1 = math.cos(k * x1)
    kr = 2.0 * k * r1
    bound = (A * k * k) * min(abs(s1) + kr, 1.0) * (
        abs(dy1) + (2.0 * A * k) * r1 * min(abs(c1) + kr, 1.0))
    if bound >= 1.0:
        out = geom._solve(np.array([px]), np.array([py]), np.array([x1]), tol)
        return tuple(float(v[0]) for v in out)
    a, b, x = px - r1, px + r1, x1
    Ak, Ak2, Ak3 = A * k, A * k * k, A * k ** 3
    small = math.sqrt(tol * geom.wavelength)
    s, c = s1, c1
    for it in range(100):
        if it:
            s, c = math.sin(k * x), math.cos(k * x)
        xe = x
        akc = Ak * c
        dy = A * s - py
        phi = (x - px) + akc * dy
        dphi = 1.0 + akc * akc - Ak2 * s * dy
        ddphi = -(Ak3 * c) * (3.0 * A * s + dy)
        if phi < 0:
            a = x
        elif phi > 0:
            b = x
        den = 2.0 * dphi * dphi - phi * ddphi
        xn = x - (2.0 * phi * dphi) / den if den != 0 else math.inf
        ok = a <= xn <= b
        conv = (ok and abs(xn - x) <= small) or (b - a <= tol)
        x = xn if ok else 0.5 * (a + b)
        if conv:
            break
    bb = k * (x - xe)
    b2 = bb * bb
    cb = 1.0 - b2 * (0.5 - b2 / 24.0)
    sb = bb * (1.0 - b2 / 6.0)
    sf, cf = s * cb + c * sb, c * cb - s * sb
    if abs(bb) > 1e-3:
        sf, cf = math.sin(k * x), math.cos(k * x)
    slope = Ak * cf
    tx = 1.0 / math.sqrt(1.0 + slope * slope)
    ty = slope * tx
    sy = A * sf
    return x, x, sy, tx, ty, (py - sy) * tx - (px - x) * ty


def _scalar_velocity(f0, f1, d0, d1, u0, u1, c, ct, kd):
    """Eq. (8) with eq. (11) for one 2-D direction, in Python floats (the
    operations of models.fixture._velocity_single)."""
    def unit(a, b):
        amax = max(abs(a), abs(b))
        if amax > 0:
            a, b = a / amax, b / amax
        else:
            a, b = 0.0, 0.0
        n = math.sqrt(a * a + b * b)
        return (a / n, b / n) if n > 0 else (0.0, 0.0)

    e0, e1 = unit(d0, d1)
    cu = e0 * u0 + e1 * u1
    k0, k1_ = u0 - e0 * cu, u1 - e1 * cu
    un = math.sqrt(u0 * u0 + u1 * u1)
    cf = e0 * f0 + e1 * f1
    fd0, fd1 = e0 * cf, e1 * cf
    fn = math.sqrt(f0 * f0 + f1 * f1)
    k1 = 1.0 - kd
    g0 = k1 * fd0 + (kd * fn) * k0
    g1 = k1 * fd1 + (kd * fn) * k1_
    zero = math.sqrt(g0 * g0 + g1 * g1) <= (2 * np.finfo(float).eps) * (
        fn * (k1 + kd * un))
    if zero:
        q0 = q1 = 0.0
    else:
        q0, q1 = unit(g0, g1)
    cf = q0 * f0 + q1 * f1
    fd0, fd1 = q0 * cf, q1 * cf
    return c * (fd0 + ct * (f0 - fd0)), c * (fd1 + ct * (f1 - fd1))


def _scalar_path_metrics(geom, time, errors, s, e0=0.0):
    """The path metrics of :func:`_metrics` for one run that neither stops
    nor reaches its end, in Python floats (record-order sums, Simpson's rule
    on each interval as :meth:`SinePath.arc_increments`)."""
    n = len(errors)
    err = [abs(e) for e in errors]
    tot = tot2 = 0.0
    for e in err:
        tot += e
        tot2 += e * e
    late = max(err[math.floor(0.75 * (n - 1)):])
    early = max(err[:max(math.ceil(0.25 * (n - 1)), 0) + 1])
    ref = max(abs(e0) if abs(e0) > 0 else early, 1e-15)
    out = dict(mean_error=tot / n, rms_error=math.sqrt(tot2 / n), max_error=max(err),
               final_error=err[-1], execution_time=time[-1], growth=late / ref)
    ak, k = geom.amplitude * geom.wavenumber, geom.wavenumber
    sc = [min(max(x, geom.start), geom.end) for x in s]
    width = max((abs(b - a) for a, b in zip(sc, sc[1:])), default=0.0)
    panels = max(1, math.ceil(width * k / 0.05))

    def speed(x):
        c = ak * math.cos(k * x)
        return math.sqrt(1.0 + c * c)

    fs = [speed(x) for x in sc]
    area = covered = 0.0
    for i in range(n - 1):
        a, b = sc[i], sc[i + 1]
        h = (b - a) / (2 * panels)
        total = fs[i] + fs[i + 1]
        for j in range(1, 2 * panels):
            total = total + (4.0 if j % 2 else 2.0) * speed(a + j * h)
        ds = abs(h / 3.0 * total)
        area += (0.5 * (err[i + 1] + err[i])) * ds
        covered += ds
    out.update(area=area, area_px=area / PIXEL_AREA,
               mean_distance=area / covered if covered > 0 else 0.0)
    return out


def _scalar_path_reference(params, human, n_ticks, seed, path=None):
    """Per-step scalar Python loop of the default cooperative path run.

    The same model as :func:`simulate` for ``task="path"``, ``user="human"``
    on the sine path with the default sensor (no noise), robot (no lag) and
    an operator that sees the display, without arm impedance - one member,
    one tick at a time, in Python floats, with the same records (every
    camera frame and the last tick) and path metrics
    (:func:`_scalar_path_metrics`).  Used by the benchmark as the baseline
    and by the tests as an independent check of the vectorised loop.

    Returns
    -------
    dict
        ``final`` (x, y) of the tool (m), ``time``, ``states`` ((x, y) per
        record), ``forces`` ((fx, fy) per record), ``errors``, ``s`` (lists
        of the records) and ``metrics`` (dict of floats).
    """
    if human.has_arm or human.sees != "display":
        raise ValueError("the scalar reference models an operator who sees the "
                         "display, without arm impedance")
    geom = SinePath() if path is None else path
    T = params["servo_period"]
    d = round(params["servo_delay"] / T)
    N = round(params["sensor_period"] / T)
    L = round(params["sensor_latency"] / params["sensor_period"])
    dh = round(params["human_delay"] / T)
    c, ct, kd, F, Kh = (params[k] for k in ("c", "c_tau", "k_d", "force",
                                            "human_gain"))
    s_err = params["error_scale"]
    tol = _TOL_FACTOR * geom.wavelength
    rng = np.random.default_rng(seed)
    sig = _HumanSignals(human, np.array([F]), 2, T, [rng], np.array([0]))
    sig.start_push(N * T)
    px = sig._px[:, 0].tolist()
    px1 = sig._px1[:, 0].tolist()
    pc2 = sig._pc2[:, 0].tolist()
    Sx, Sy = (float(v) for v in sig.trem_x0[:, 0])
    Cx, Cy = (float(v) for v in sig.trem_x1[:, 0])
    ta, tb = (v[:, 0].tolist() for v in sig.tremor_tables(N))
    tblk = []
    chunk = N * max(1, 2048 // N)
    tx0, ty0 = (float(v) for v in geom.tangent(geom.start))
    x, y = 0.0 - ty0 * params.get("initial_error", 0.0), 0.0 + tx0 * params.get(
        "initial_error", 0.0)
    cam = (geom.start, 0.0, 0.0, tx0, ty0, 0.0)
    back = (cam, cam)
    R = L + dh // N + 3
    ring = [(tx0, ty0, 0.0)] * R
    vbuf = [(0.0, 0.0)] * (d + 1)
    errs = []
    rec_t, rec_xy, rec_f, rec_s = [], [], [], []
    fx = fy = 0.0
    noise = None
    Dt = (tx0, ty0)
    u = (0.0, 0.0)
    push = F
    fbase = (0.0, 0.0)
    sq = math.sqrt(2.0 / 3.0)
    for k in range(n_ticks + 1):
        if k % chunk == 0 and k < n_ticks:
            nz = sig.noise_chunk(min(chunk, n_ticks - k))
            noise = None if nz is None else nz[:, :, 0].T.tolist()
            k0 = k
        frame = k % N == 0
        if frame:
            j = k // N
            c2 = back[0]  # the closest point two frames back (as _guess)
            g = c2[0] + ((x - c2[1]) * c2[3] + (y - c2[2]) * c2[4]) * c2[3]
            cam = _scalar_closest(geom, x, y, g, tol)
            back = (back[1], cam)
            ring[j % R] = (cam[3], cam[4], cam[5])
            errs.append(cam[5])
            rec_t.append(k * T)
            rec_xy.append((x, y))
            rec_s.append(cam[0])
            jf = j - L
            tx, ty, ef = ring[jf % R] if jf >= 0 else (tx0, ty0, 0.0)
            Dt = (tx, ty)
            u = ((s_err * ef) * ty, -(s_err * ef) * tx)
            if human.push_variation:
                ssum = (px[0] + px[1]) + px[2]
                px, px1 = px1, [c * b - a for c, b, a in zip(pc2, px1, px)]
                push = F * max(1.0 + (human.push_variation * sq) * ssum, 0.0)
            if human.tremor and k < n_ticks:  # this frame's tremor block
                nb = min(N, n_ticks - k)
                tblk = [(ta[i] * Cx - tb[i] * Sx, ta[i] * Cy - tb[i] * Sy)
                        for i in range(nb)]
                Sx, Cx = ta[nb] * Cx - tb[nb] * Sx, ta[nb + 1] * Cx - tb[nb + 1] * Sx
                Sy, Cy = ta[nb] * Cy - tb[nb] * Sy, ta[nb + 1] * Cy - tb[nb + 1] * Sy
                kf = k
        if k == n_ticks:
            if frame:  # this record's force: the last tick's
                rec_f.append((fx, fy))
            break
        if frame or (k - dh) % N == 0:
            jh = (k - dh) // N - L
            eh = ring[jh % R][2] if (k >= dh and jh >= 0) else 0.0
            fbase = (push * Dt[0] + (Kh * eh) * Dt[1],
                     push * Dt[1] + -(Kh * eh) * Dt[0])
        fx, fy = fbase
        if human.tremor:
            fx, fy = fx + tblk[k - kf][0], fy + tblk[k - kf][1]
        if noise is not None:
            fx, fy = fx + noise[0][k - k0], fy + noise[1][k - k0]
        if frame:
            rec_f.append((fx, fy))
        v = _scalar_velocity(fx, fy, Dt[0], Dt[1], u[0], u[1], c, ct, kd)
        if d:
            vbuf[k % (d + 1)] = v
            va = vbuf[(k + 1) % (d + 1)]
        else:
            va = v
        x += T * va[0]
        y += T * va[1]
    if n_ticks % N:  # the run ends between frames: the last record (with
        # the error of the last frame, as simulate)
        rec_t.append(n_ticks * T)
        rec_xy.append((x, y))
        rec_s.append(cam[0])
        errs.append(cam[5])
        rec_f.append((fx, fy))
    metrics = _scalar_path_metrics(geom, rec_t, errs, rec_s,
                                   params.get("initial_error", 0.0))
    return dict(final=(x, y), time=rec_t, states=rec_xy, forces=rec_f,
                errors=errs, s=rec_s, metrics=metrics)


# --------------------------------------------------------------------------
# a batch split over worker processes (the benchmark's 2-core configuration)
# --------------------------------------------------------------------------
def _simulate_chunk(task, user, kwargs):
    """Worker: one :func:`simulate` call (module level, so it pickles).  The
    path task's ``tool`` (the states with a zero z) is left out of the
    transfer and rebuilt by :func:`_merge_batches`."""
    r = simulate(task, user, **kwargs)
    if task == "path":
        from dataclasses import replace

        r = replace(r, tool=None)
    return r


def _warm_worker():
    """Worker initializer: imports and a tiny run, before any timing."""
    simulate("path", "human", duration=0.1, seed=[0, 1], progress=False)


def _simulate_split(executor, workers, task, user, seed, **kwargs):
    """:func:`simulate` of a 1-D batch of seeds, split into ``workers``
    consecutive chunks run on ``executor``, merged into one result."""
    seed = np.asarray(seed)
    bounds = np.linspace(0, seed.size, workers + 1).round().astype(int)
    futures = [executor.submit(_simulate_chunk, task, user,
                               dict(kwargs, seed=seed[a:b]))
               for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    return _merge_batches([f.result() for f in futures])


def benchmark_simulation(n_batch=1000, *, n_baseline=4, duration=12.0, seed=0,
                         k_d=None, c_tau=None, human=None, repeat=7,
                         workers=None):
    """Robot steps per second: a batch of path runs against a scalar loop.

    Runs ``n_batch`` cooperative path-task simulations (the documented
    defaults: sine path, :class:`HumanModel` operator seeing the 30 Hz
    display, with tremor and push variation; seeds ``seed .. seed + n_batch
    - 1``) in one vectorised batch in this process, the same batch split
    into ``workers`` consecutive chunks run by as many worker processes
    (:class:`concurrent.futures.ProcessPoolExecutor`, started and warmed up
    before any timing; the chunks' results are merged into the result of
    the whole batch, and checked to equal the single-process one bitwise),
    and the first ``n_baseline`` of the same runs through
    :func:`_scalar_path_reference` - a per-step scalar Python loop of the
    same model in Python floats, with the same records and path metrics -
    side by side in this process, checking that it gives the same final
    tool positions and metrics.  Each measurement is the
    best of ``repeat`` (wall clock), the configurations alternating so that
    they see the same machine load; the single process and the scalar loop
    are also timed in process CPU time, which other processes' load does
    not inflate.

    Parameters
    ----------
    n_batch : int
        Batch size (>= 1).
    n_baseline : int
        Runs of the scalar loop (>= 1; it is slow).
    duration : float
        Simulated time per run (s); the path is long enough that no run
        reaches its end.
    seed : int
        First seed.
    k_d, c_tau : float, optional
        Gains (default ``paper_design("path", "human")``).
    human : HumanModel, optional
        Operator extras (default ``HumanModel()``).
    repeat : int
        Repetitions of each measurement (the best counts; default 7: the
        batch runs about five times longer than the baseline, and on a
        shared machine a longer run needs more tries to be undisturbed).
    workers : int, optional
        Processes of the split configuration (default ``min(2, CPUs)``;
        1 measures the single process only).

    Returns
    -------
    dict
        ``sim_steps_per_s`` (batch robot steps per wall-clock second of the
        faster configuration, named by ``sim_config``: ``"1 process"`` or
        ``"<w> processes"``), ``sim_steps_per_s_1proc`` and (``workers > 1``)
        ``sim_steps_per_s_<w>proc``, ``sim_baseline_steps_per_s`` (the
        scalar loop's), ``sim_speedup`` (best configuration over the scalar
        loop) and ``sim_speedup_1proc``; in CPU time
        ``sim_cpu_steps_per_s_1proc``, ``sim_baseline_cpu_steps_per_s`` and
        ``sim_cpu_speedup_1proc``; ``n_batch``, ``n_baseline``, ``n_ticks``,
        ``workers``, ``batch_seconds`` (best configuration),
        ``batch_seconds_1proc``, ``batch_seconds_<w>proc``,
        ``baseline_seconds``, ``max_position_difference_m`` (batch against
        scalar loop, final positions; 0 when they agree bitwise),
        ``split_bitwise_equal`` (the merged result of the worker processes
        equals the single-process result in every array and metric) and
        ``load_average_start``, ``load_average`` (the machine's 1-minute
        load before and after the measurements, for context).
    """
    import os

    if workers is None:
        workers = min(2, os.cpu_count() or 1)
    for name, v, lo in (("n_batch", n_batch, 1), ("n_baseline", n_baseline, 1),
                        ("repeat", repeat, 1), ("workers", workers, 1)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
            raise ValueError(f"{name}={v!r} must be an integer >= {lo}")
    workers = int(min(workers, n_batch))
    duration = _scalar_time(duration, "duration", positive=True)
    if human is None:
        human = HumanModel()
    p = paper_design("path", "human")
    if k_d is not None:
        p["k_d"] = float(k_d)
    if c_tau is not None:
        p["c_tau"] = float(c_tau)
    load_start = float(os.getloadavg()[0])
    seeds = np.arange(seed, seed + n_batch)
    # long enough a path that no run reaches its end inside `duration`
    geom = SinePath(end=SinePath().wavelength * 100)
    kw = {k: p[k] for k in CANONICAL_KEYWORDS}
    kw.update(duration=duration, path=geom, human=human, progress=False)
    simulate("path", "human", seed=seed, **dict(kw, duration=10 * p["servo_period"]))
    n_ticks = int(math.ceil(duration / p["servo_period"] - 1e-9))
    nb = min(n_baseline, n_batch)
    pool = None
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        pool = ProcessPoolExecutor(workers, initializer=_warm_worker)
    try:
        if pool is not None:  # start and warm every worker before timing
            for f in [pool.submit(_time.sleep, 0.2) for _ in range(workers)]:
                f.result()
            _simulate_split(pool, workers, "path", "human", seeds, **kw)
        t_one = t_split = t_base = c_one = c_base = math.inf
        for _ in range(repeat):  # interleaved, so that all see the same load
            t0, c0 = _time.perf_counter(), _time.process_time()
            r = simulate("path", "human", seed=seeds, **kw)
            t_one = min(t_one, _time.perf_counter() - t0)
            c_one = min(c_one, _time.process_time() - c0)
            if pool is not None:
                t0 = _time.perf_counter()
                rs = _simulate_split(pool, workers, "path", "human", seeds, **kw)
                t_split = min(t_split, _time.perf_counter() - t0)
            t0, c0 = _time.perf_counter(), _time.process_time()
            ref = [_scalar_path_reference(p, human, n_ticks, int(s), path=geom)
                   for s in seeds[:nb]]
            t_base = min(t_base, _time.perf_counter() - t0)
            c_base = min(c_base, _time.process_time() - c0)
    finally:
        if pool is not None:
            pool.shutdown()
    if int(r.options["n_ticks"]) != n_ticks:
        raise RuntimeError("batch and scalar loop ran different tick counts")
    final = r.states[-1]
    diff = max(max(abs(final[i, 0] - ref[i]["final"][0]),
                   abs(final[i, 1] - ref[i]["final"][1])) for i in range(nb))
    # the scalar runs' metrics against the batch's (the same formulas in
    # Python floats; numpy's and libm's cos may differ in the last bit)
    mdiff = max(abs(ref[i]["metrics"][key] - float(r.metrics[key][i]))
                / max(abs(float(r.metrics[key][i])), 1e-300)
                for i in range(nb) for key in ref[i]["metrics"])
    steps = n_batch * n_ticks
    base_rate = nb * n_ticks / t_base
    out = dict(sim_steps_per_s_1proc=steps / t_one,
               sim_baseline_steps_per_s=base_rate,
               sim_speedup_1proc=steps / t_one / base_rate,
               sim_cpu_steps_per_s_1proc=steps / c_one,
               sim_baseline_cpu_steps_per_s=nb * n_ticks / c_base,
               sim_cpu_speedup_1proc=(steps / c_one) / (nb * n_ticks / c_base),
               n_batch=int(n_batch), n_baseline=int(nb), n_ticks=n_ticks,
               workers=workers, batch_seconds_1proc=t_one,
               baseline_seconds=t_base,
               max_position_difference_m=float(diff),
               max_metric_rel_difference=float(mdiff))
    best, config = t_one, "1 process"
    if pool is not None:
        out[f"sim_steps_per_s_{workers}proc"] = steps / t_split
        out[f"batch_seconds_{workers}proc"] = t_split
        out["split_bitwise_equal"] = _results_equal(rs, r)
        if t_split < best:
            best, config = t_split, f"{workers} processes"
    out.update(sim_steps_per_s=steps / best, sim_config=config,
               sim_speedup=steps / best / base_rate, batch_seconds=best,
               load_average_start=load_start,
               load_average=float(os.getloadavg()[0]))
    return out
