r"""Stage timers and work counters of the polynomial kernels (off by default).

The benchmark (:mod:`bench.bench_maps`, ``floor``) runs a map inside
:func:`profiled` and reads, per stage of the kernels
(:mod:`analysis.polyradius`, :mod:`analysis.polydelay`,
:mod:`analysis.polycluster`, the closed-form coefficients): its exclusive
wall and CPU time (:func:`time.perf_counter`, :func:`time.process_time`;
the time of the stages nested in it is theirs), the cells (rows) it
handled, and the numpy work its kernels count with :func:`work` (element
operations by kind, and numpy calls).

Off (no :func:`profiled` active) :func:`stage` returns one shared no-op
context and :func:`work` returns at once: a global read and a call, about
0.1 us, a few hundred times per map (measured: under 0.1 ms of a 150 ms
map).

Work kinds (the benchmark prices each at numpy's measured per-element cost
on this machine): ``"c"`` complex multiply or add, ``"r"`` real multiply,
add or compare, ``"f"`` ``abs``/``log``/``sqrt`` (a libm call or a complex
modulus per element), ``"a"`` ``angle``/``exp``/``cos`` (complex argument,
complex exponential), ``"fft"`` (elements times ``log2`` of the length); ``"s"`` seconds of
CPU measured directly (LAPACK's batched eigenvalues, not elementwise work).
"""

from __future__ import annotations

import time
from contextlib import contextmanager

__all__ = ["stage", "work", "profiled", "Recorder", "KINDS"]

#: Work kinds counted by :func:`work` (module docstring).
KINDS = ("c", "r", "f", "a", "fft", "s")

_REC = None  # the active Recorder, or None (off)


class _Off:
    """The context :func:`stage` returns when profiling is off."""

    __slots__ = ()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def add_cells(self, n):
        pass


_OFF = _Off()


class _Stage:
    __slots__ = ("rec", "name", "cells", "t0", "c0", "child_w", "child_c")

    def __init__(self, rec, name, cells):
        self.rec, self.name, self.cells = rec, name, int(cells)

    def add_cells(self, n):
        """Count ``n`` more cells (rows) to the stage (known only inside it)."""
        self.cells += int(n)

    def __enter__(self):
        self.child_w = self.child_c = 0.0
        self.rec.stack.append(self)
        self.c0, self.t0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        w = time.perf_counter() - self.t0
        c = time.process_time() - self.c0
        rec = self.rec
        rec.stack.pop()
        s = rec._entry(self.name)
        s["wall_s"] += w - self.child_w
        s["cpu_s"] += c - self.child_c
        s["cells"] += self.cells
        s["entries"] += 1
        if rec.stack:
            parent = rec.stack[-1]
            parent.child_w += w
            parent.child_c += c
        return False


class Recorder:
    """Per-stage exclusive times, cells and counted work of one run.

    ``stages`` maps a stage name to ``wall_s``, ``cpu_s`` (exclusive),
    ``cells`` (summed over its entries), ``entries``, ``calls`` (numpy
    calls counted by :func:`work`) and ``work`` (kind -> element
    operations).  Work counted outside every stage goes to ``"(none)"``.
    """

    def __init__(self):
        self.stages = {}
        self.stack = []

    def _entry(self, name):
        s = self.stages.get(name)
        if s is None:
            s = self.stages[name] = dict(wall_s=0.0, cpu_s=0.0, cells=0, entries=0,
                                         calls=0, work={k: 0.0 for k in KINDS})
        return s

    def add_work(self, kind, elems, calls):
        s = self._entry(self.stack[-1].name if self.stack else "(none)")
        s["work"][kind] += float(elems)
        s["calls"] += int(calls)


def stage(name, cells=0):
    """Context timing stage ``name`` (``cells`` rows handled) when profiling."""
    rec = _REC
    if rec is None:
        return _OFF
    return _Stage(rec, name, cells)


def work(kind, elems, calls=1):
    """Count ``calls`` numpy calls of ``elems`` element operations in all, of
    kind ``kind`` (:data:`KINDS`), to the innermost active stage."""
    rec = _REC
    if rec is not None:
        rec.add_work(kind, elems, calls)


def active():
    """True while a :func:`profiled` run is active."""
    return _REC is not None


@contextmanager
def profiled():
    """Run the block with the stage timers and work counters on; yields the
    :class:`Recorder` (not re-entrant: an inner call gets its own)."""
    global _REC
    prev, rec = _REC, Recorder()
    _REC = rec
    try:
        yield rec
    finally:
        _REC = prev
