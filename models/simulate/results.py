"""The simulator's result (:class:`SimulationResult`), its recording
buffers and metrics, and the merge of batch chunks."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import PIXEL_AREA

__all__ = ["SimulationResult"]


# --------------------------------------------------------------------------
# result
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class SimulationResult:
    """Trajectories and metrics of a (batch of) simulation(s).

    Array axes: ``n`` recorded ticks first, then the batch shape ``...``
    (empty for a single run).

    Attributes
    ----------
    task, user : str
    time : ndarray, shape (n,)
        Recording times (s).
    states : ndarray, shape (n, ..., q)
        Path: tool position ``(x, y)`` (m).  RCM: joints
        ``q = [x y z theta1 theta2 theta3]`` (eq. 14; m and rad).
    tool : ndarray, shape (n, ..., 3)
        Tool tip (m; the RCM tip at unit tool length from the RCM point).
    forces : ndarray, shape (n, ..., m)
        User force on the handle (N; RCM: torque, N m, base frame).
    errors : ndarray, shape (n, ..., )
        True signed error (path: normal offset, m, + to the left of the
        direction of travel; RCM: cone-angle deviation, rad, + outwards).
    metrics : dict of ndarray, each of the batch shape
        ``mean_error``, ``rms_error``, ``max_error``, ``final_error``
        (absolute values, in ``error_unit``, over the run up to the end point,
        the last revolution or divergence), ``execution_time`` (s: start to
        end point for the path, to the last revolution for the cone, or the
        run time), ``growth`` (the largest ``|e|`` over the last quarter of
        that run divided by ``|initial_error|``, or by the largest ``|e|``
        over the first quarter when the initial error is 0; > 1 grows, < 1
        decays), ``completed`` (end point reached / revolutions done).  Path
        only: ``area`` (m^2, the area between the tool trajectory and the
        path from the start to the end point reached, ``int |e| ds``),
        ``area_px`` (that area in pixels of 0.002 mm^2, the paper's error
        unit of Tables I-II as we read it), ``mean_distance`` (``area`` over
        the arc length covered, m).  RCM only: ``revolutions``.
    diverged : ndarray of bool, batch shape
    divergence_time : ndarray, batch shape
        Time of divergence (s), ``inf`` where the member did not diverge.
    error_unit : str
        ``"m"`` (path) or ``"rad"`` (RCM).
    along : ndarray, shape (n, ...), optional
        Position along the reference at each record: path, the ``x`` of the
        closest point of the true error (m); RCM, the tool's azimuth about
        the cone axis (rad, unwrapped).
    params : dict
        The canonical keywords used (batched ones broadcast to the batch
        shape), ``seed`` and ``initial_error``.
    options : dict
        The model options (geometry, human model, robot, sensor, bounds).
    """

    task: str
    user: str
    time: np.ndarray
    states: np.ndarray
    tool: np.ndarray
    forces: np.ndarray
    errors: np.ndarray
    metrics: dict
    diverged: np.ndarray
    divergence_time: np.ndarray
    error_unit: str
    params: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    along: np.ndarray = None

    @property
    def batch_shape(self):
        """The batch shape ``...`` (``()`` for a single run)."""
        return self.diverged.shape

    def member(self, index):
        """The result of one member (``index`` into the batch shape)."""
        index = np.index_exp[index] if not isinstance(index, tuple) else index
        if len(index) != len(self.batch_shape):
            raise ValueError(
                f"index={index!r} must have {len(self.batch_shape)} entries "
                f"(batch shape {self.batch_shape})")
        sl = (slice(None),) + index

        def pick(v):
            return v[index] if np.ndim(v) >= len(self.batch_shape) else v

        return SimulationResult(
            self.task, self.user, self.time, self.states[sl], self.tool[sl],
            self.forces[sl], self.errors[sl],
            {k: np.asarray(v)[index] for k, v in self.metrics.items()},
            self.diverged[index], self.divergence_time[index],
            self.error_unit,
            {k: (np.broadcast_to(v, self.batch_shape)[index]
                 if np.ndim(v) else v) for k, v in self.params.items()},
            self.options, None if self.along is None else self.along[sl])

    def oscillation(self, index=None, **options):
        """Sustained oscillation in the recorded error of one member.

        :func:`models.simulate.oscillation.detect_oscillation` over the last
        half of the valid run (to the end point, the last revolution or the
        divergence); ``options`` are its keywords.

        Returns
        -------
        Oscillation
        """
        from .oscillation import detect_oscillation

        r = self if index is None else self.member(index)
        if r.batch_shape:
            raise ValueError("oscillation() needs a single member: pass index=")
        stop = float(r.divergence_time) if bool(r.diverged) else \
            float(r.metrics["execution_time"])
        return detect_oscillation(r.time, r.errors, stop_time=stop, **options)

    def summary(self, index=None):
        """A JSON-friendly dict of the metrics of one member (floats)."""
        r = self if index is None else self.member(index)
        if r.batch_shape:
            raise ValueError("summary() needs a single member: pass index=")
        out = {k: (bool(v) if np.asarray(v).dtype == bool else float(v))
               for k, v in r.metrics.items()}
        out["diverged"] = bool(r.diverged)
        dt = float(r.divergence_time)
        out["divergence_time_s"] = dt if math.isfinite(dt) else None
        out["error_unit"] = r.error_unit
        out["duration_s"] = float(r.time[-1]) if r.time.size else 0.0
        return out


# --------------------------------------------------------------------------
# recording
# --------------------------------------------------------------------------
class _Recorder:
    """Preallocated recording buffers (component-first per record)."""

    def __init__(self, n_ticks, stride, B, n_state, m, pad=0):
        n = n_ticks // stride + 2  # every stride-th tick and the last
        self.i = 0
        self.time = np.empty(n)
        # ``pad`` zero rows after the state's (the path's tool z = 0): the
        # states are a view of the padded buffer (np.zeros: the zero rows
        # are never written)
        self.buf = np.zeros((n, n_state + pad, B)) if pad else \
            np.empty((n, n_state, B))
        self.states = self.buf[:, :n_state]
        self.forces = np.empty((n, m, B))
        self.errors = np.empty((n, B))
        self.extra = np.empty((n, B))

    def add(self, t, states, forces, errors, extra):
        i = self.i
        self.time[i] = t
        self.states[i] = states
        self.forces[i] = forces
        self.errors[i] = errors
        self.extra[i] = extra
        self.i = i + 1

    def padded(self):
        """The recorded states with their zero rows, (n records, B, n_state +
        pad)."""
        return np.moveaxis(self.buf[:self.i], 1, -1)

    def arrays(self):
        n = self.i
        return (self.time[:n], np.moveaxis(self.states[:n], 1, -1),
                np.moveaxis(self.forces[:n], 1, -1), self.errors[:n],
                self.extra[:n])


# --------------------------------------------------------------------------
# metrics
# --------------------------------------------------------------------------
def _arc_increments(geom, s, panels, out=None, rows=32):
    """``|geom.arc_increments(s, panels)|`` computed ``rows`` intervals at a
    time (elementwise, so the same numbers; the temporaries stay in cache)."""
    n = s.shape[0]
    if out is None:
        out = np.empty((n - 1,) + s.shape[1:])
    for r0 in range(0, n - 1, rows):
        r1 = min(r0 + rows, n - 1)
        np.abs(geom.arc_increments(s[r0:r1 + 1], panels), out=out[r0:r1])
    return out


def _simpson_panels(geom, s, rows=64):
    """``geom.simpson_panels(s)`` from ``rows`` intervals at a time: the
    panels grow monotonically with the widest interval, so the largest
    count over the chunks is the count of the whole."""
    n = s.shape[0]
    out = None
    for r0 in range(0, max(n - 1, 1), rows):
        p = geom.simpson_panels(s[r0:min(r0 + rows, n - 1) + 1])
        out = p if out is None else np.maximum(out, p)
    return out


def _metrics(task, geom, raw, e0, n_rev):
    # Arrays are (n records, B members).  Sums run along axis 0, which numpy
    # accumulates record by record (in order) for every column when B >= 2;
    # a single member is padded to two columns so that it is summed the same
    # way, and a member's metrics do not depend on its batch (bitwise).
    t = raw["time"]
    err = np.abs(raw["errors"])
    n, B = err.shape
    pad = B == 1

    def cols(x):
        return np.concatenate([x, x], axis=1) if pad else x

    def unpad(x):
        return x[:1] if pad else x

    err2 = cols(err)
    stop = np.where(raw["diverged"], raw["divergence_time"], np.inf)
    if task == "path" or n_rev is not None:
        stop = np.where(raw["done"], np.minimum(stop, raw["end_time"]), stop)
    # records up to the stop time, plus the first record at/after it
    t_last = t[-1] if n else 0.0
    stop_eff = np.minimum(stop, t_last)
    idx_last = np.searchsorted(t, stop_eff - 1e-12, side="left")
    idx_last = np.clip(idx_last, 0, n - 1)
    il2 = cols(idx_last[None, :])[0]
    rows = np.arange(n)[:, None]
    # every member valid to the last record (no stop): the masks below are
    # all True and the masked arrays are the arrays themselves (the same
    # values in the same layout, so the same reductions)
    full = bool(np.all(idx_last == n - 1))
    valid = True if full else rows <= il2[None, :]   # (n, B)
    cnt = np.full(B + pad, n) if full else valid.sum(axis=0)
    e_valid = err2 if full else np.where(valid, err2, 0.0)
    mean = unpad(e_valid.sum(axis=0) / cnt)
    rms = unpad(np.sqrt((e_valid * e_valid).sum(axis=0) / cnt))
    mx = unpad(e_valid.max(axis=0))
    final = err[idx_last, np.arange(B)]
    # growth over the last quarter of the valid window
    if full:  # (|e| >= 0: the zeros of the masked maxima never win)
        late = unpad(err2[math.floor(0.75 * (n - 1)):].max(axis=0))
        early = unpad(err2[:max(math.ceil(0.25 * (n - 1)), 0) + 1].max(axis=0))
    else:
        q_start = np.floor(0.75 * il2).astype(int)
        late = unpad(np.where((rows >= q_start[None, :]) & valid, err2,
                              0.0).max(axis=0))
        early_end = np.maximum(np.ceil(0.25 * il2).astype(int), 0)
        early = unpad(np.where(rows <= early_end[None, :], err2, 0.0).max(axis=0))
    ref = np.where(np.abs(e0) > 0, np.abs(e0), early)
    ref = np.maximum(ref, 1e-15)
    growth = late / ref
    exec_time = np.where(np.isfinite(stop), np.minimum(stop, t_last), t_last)
    if task == "path":
        exec_time = np.where(raw["done"], raw["end_time"], exec_time)
    out = dict(mean_error=mean, rms_error=rms, max_error=mx, final_error=final,
               execution_time=exec_time, growth=growth,
               completed=raw["done"].copy())
    if task == "path":
        s = np.clip(raw["s"], geom.start, geom.end)
        if n > 1:
            # Simpson panels chosen per member (independent of the batch)
            ds = np.empty((n - 1, B))
            panels = _simpson_panels(geom, s)
            for pn in np.unique(panels):
                sel = panels == pn
                if sel.all():
                    _arc_increments(geom, s, int(pn), ds)
                else:
                    ds[:, sel] = _arc_increments(geom, s[:, sel], int(pn))
            ds = cols(ds)
            pair_valid = True if full else valid[1:] & valid[:-1]
            seg = (0.5 * (err2[1:] + err2[:-1])) * ds
        else:
            ds = seg = np.zeros((0, B + pad))
            pair_valid = np.zeros((0, B + pad), bool)
        if pair_valid is True:
            area, covered = unpad(seg.sum(axis=0)), unpad(ds.sum(axis=0))
        else:
            area = unpad(np.where(pair_valid, seg, 0.0).sum(axis=0))
            covered = unpad(np.where(pair_valid, ds, 0.0).sum(axis=0))
        out["area"] = area
        out["area_px"] = area / PIXEL_AREA
        out["mean_distance"] = np.divide(area, covered, out=np.zeros(B),
                                         where=covered > 0)
    else:
        az = raw["azimuth"]
        out["revolutions"] = np.abs(az[idx_last, np.arange(B)]) / (2 * math.pi)
    return out


# --------------------------------------------------------------------------
# batches
# --------------------------------------------------------------------------
def _merge_batches(parts):
    """Concatenate results of consecutive 1-D batch chunks along the batch
    axis into the result of the whole batch (bitwise: the members of a batch
    are independent, see ``simulate``)."""
    first = parts[0]
    for r in parts[1:]:
        if len(r.batch_shape) != 1 or r.options["n_ticks"] != first.options["n_ticks"] \
                or not np.array_equal(r.time, first.time):
            raise RuntimeError("batch chunks ran different tick counts; they "
                               "cannot be merged")

    def cat(get, axis):
        return np.concatenate([get(r) for r in parts], axis=axis)

    params = {k: (cat(lambda r: r.params[k], 0) if np.ndim(v) else v)
              for k, v in first.params.items()}
    states = cat(lambda r: r.states, 1)
    if first.tool is None:  # the path task's, as _run_path builds it
        tool = np.concatenate([states, np.zeros(states.shape[:-1] + (1,))],
                              axis=-1)
    else:
        tool = cat(lambda r: r.tool, 1)
    return SimulationResult(
        task=first.task, user=first.user, time=first.time,
        states=states, tool=tool,
        forces=cat(lambda r: r.forces, 1), errors=cat(lambda r: r.errors, 1),
        metrics={k: cat(lambda r: r.metrics[k], 0) for k in first.metrics},
        diverged=cat(lambda r: r.diverged, 0),
        divergence_time=cat(lambda r: r.divergence_time, 0),
        error_unit=first.error_unit, params=params, options=first.options,
        along=cat(lambda r: r.along, 1))



def _results_equal(a, b):
    """True when two results hold bitwise equal arrays and metrics."""
    arrays = ("time", "states", "tool", "forces", "errors", "diverged",
              "divergence_time", "along")
    return (all(np.array_equal(getattr(a, k), getattr(b, k)) for k in arrays)
            and a.metrics.keys() == b.metrics.keys()
            and all(np.array_equal(a.metrics[k], b.metrics[k]) for k in a.metrics)
            and a.options["n_ticks"] == b.options["n_ticks"])

