"""analysis.heap: the programs' glibc heap setting.

Made by the programs (analysis._cli.run_main), off with VFSTAB_KEEP_HEAP=0,
never by the library (a fresh process's gain_map does not import it), and
what it does: glibc keeps the freed top of its heap instead of returning it
(reference: glibc's own accounting, mallinfo2's ``arena``, the bytes of the
main heap, and the kernel's minor-fault count; neither comes from this
module).  Each check runs in a fresh process: the setting is process-wide.
"""

import ast
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir)
GLIBC = sys.platform.startswith("linux") and (os.confstr("CS_GNU_LIBC_VERSION") or ""
                                               ).startswith("glibc")


def _child(code, **env):
    e = {k: v for k, v in os.environ.items()
         if k != "VFSTAB_KEEP_HEAP" and not k.startswith("MALLOC_")}
    e.update(PYTHONPATH=os.path.abspath(ROOT), MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1",
             **env)
    p = subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


_LIBRARY_THEN_PROGRAM = """
import json, sys
from analysis.gainmap import gain_map
m = gain_map("rcm", "human", x=("force", 1.0, 3.0, 3), y=("k_d", 0.05, 0.5, 3),
             boundary=False)
library = "analysis.heap" in sys.modules
from analysis._cli import run_main
from analysis import heap
seen = []
code = run_main(lambda: seen.append(heap.heap_setting()) or 0, "x.py")
print(json.dumps({"library_imported_heap": library, "cells": int(m.stable.size),
                  "code": code, "in_main": seen[0]}))
"""


@pytest.mark.skipif(not GLIBC, reason="glibc only")
def test_run_main_keeps_the_heap_gain_map_never_imports_it():
    got = _child(_LIBRARY_THEN_PROGRAM)
    assert got["cells"] == 9 and got["library_imported_heap"] is False
    assert got["code"] == 0
    s = got["in_main"]  # the setting is made before main runs
    assert s["kept"] is True and s["mmap_threshold"] == 32 << 20
    assert s["trim_threshold"] == 64 << 20 and s["libc"].startswith("glibc")


def test_the_switch_turns_it_off():
    got = _child(_LIBRARY_THEN_PROGRAM, VFSTAB_KEEP_HEAP="0")
    assert got["code"] == 0 and got["in_main"]["kept"] is False
    assert (got["in_main"]["reason"] == "off: VFSTAB_KEEP_HEAP=0" if GLIBC
            else got["in_main"]["reason"])


def test_every_program_runs_under_run_main_with_the_setting():
    # reference: the scripts' source (ast); bench.py alone defers the
    # setting (it measures glibc's defaults first, then makes it itself)
    deferred = set()
    calls = {}
    for name in sorted(os.listdir(os.path.join(ROOT, "scripts"))):
        if not name.endswith(".py") or name.startswith("_"):
            continue
        with open(os.path.join(ROOT, "scripts", name), encoding="utf-8") as fh:
            tree = ast.parse(fh.read())
        found = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and getattr(n.func, "id", None) in ("exit_main", "run_main")]
        calls[name] = len(found)
        for n in found:
            kw = {k.arg: k.value for k in n.keywords}
            if "keep_heap" in kw:
                assert isinstance(kw["keep_heap"], ast.Constant), name
                if kw["keep_heap"].value is False:
                    deferred.add(name)
    assert len(calls) >= 15 and all(n == 1 for n in calls.values()), calls
    assert deferred == {"bench.py"}


_FAULTS = """
import json, resource, sys
import numpy as np
from analysis import heap
kept = heap.keep_freed_heap() if sys.argv[1] == "keep" else False
import ctypes
class MI(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks",
                "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL(None)
libc.mallinfo2.restype = MI
big = np.ones(160_000)  # 1.28 MB, the README rcm/human map's largest block
del big  # freed: glibc's dynamic thresholds become 1.28 / 2.56 MB
def cycle():  # 10 MB of numpy temporaries in 512 KB pieces, then freed
    parts = [np.ones(65_536) for _ in range(20)]
    peak = libc.mallinfo2().arena
    del parts
    return peak
base = libc.mallinfo2().arena
cycle()
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
peak = min(cycle() for _ in range(5))
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0
print(json.dumps({"kept": kept, "base_arena": base, "peak_arena": peak,
                  "after_arena": libc.mallinfo2().arena, "faults": faults}))
"""


@pytest.mark.skipif(not GLIBC, reason="glibc only")
def test_kept_heap_is_not_trimmed_and_not_faulted_in_again():
    import numpy as np

    if np.lib.NumpyVersion(np.__version__) < "1.22.0":
        pytest.skip("numpy's allocator before 1.22")
    default = _child(_FAULTS.replace("sys.argv[1]", "'default'"))
    kept = _child(_FAULTS.replace("sys.argv[1]", "'keep'"))
    off = _child(_FAULTS.replace("sys.argv[1]", "'keep'"), VFSTAB_KEEP_HEAP="0")
    mb = 1 << 20
    for d in (default, kept, off):  # the 20 pieces came from the main heap
        assert d["peak_arena"] - d["base_arena"] >= 8 * mb  # of 10 MB
    # glibc's defaults: the free top (10 MB > 2.56 MB) goes back to the kernel
    for d in (default, off):
        assert d["peak_arena"] - d["after_arena"] >= 8 * mb
    assert kept["kept"] is True and off["kept"] is False
    assert kept["after_arena"] == kept["peak_arena"]  # kept
    with open("/sys/kernel/mm/transparent_hugepage/enabled") as fh:
        thp_always = "[always]" in fh.read()
    if not thp_always:  # 4 KB pages: each trimmed cycle faults ~2 560 pages in again
        assert default["faults"] > 5 * 2000 and off["faults"] > 5 * 2000
        assert kept["faults"] < 200


@pytest.mark.parametrize("kw", [dict(mmap_threshold=-1), dict(mmap_threshold=(32 << 20) + 1),
                                dict(mmap_threshold=1.5), dict(trim_threshold=True),
                                dict(trim_threshold=2**31), dict(trim_threshold="64")])
def test_bad_thresholds_are_refused_by_name(kw):
    # checked before anything is set (this test's process keeps glibc's state)
    import re

    from analysis.heap import keep_freed_heap

    (name, value), = kw.items()
    with pytest.raises(ValueError, match=re.escape(f"{name}={value!r} is outside")):
        keep_freed_heap(**kw)


def test_first_pass_takes_the_whole_chunk_only_with_the_setting_same_map(monkeypatch):
    # reference: the same map with the first pass in 8 192-row pieces (its
    # rows are independent); the cells > 8 192 so the two differ in calls
    import numpy as np

    import analysis.polynodes as pn
    from analysis import heap
    from analysis.gainmap import gain_map

    monkeypatch.setattr(heap, "_applied", None)
    assert pn._first_pass_chunk() == pn._DOM_CHUNK == 8192
    monkeypatch.setattr(heap, "_applied", {"mmap_threshold": 1, "trim_threshold": 1})
    assert pn._first_pass_chunk() == pn._FIRST_PASS_WHOLE == 65536
    rows = []
    orig = pn._pr._delay_line_radius
    monkeypatch.setattr(pn._pr, "_delay_line_radius",
                        lambda cv, *a, **k: rows.append(cv.shape[0]) or orig(cv, *a, **k))
    maps = []
    for chunk in (8192, None):
        monkeypatch.setattr(pn, "_FIRST_PASS_CHUNK", chunk)
        maps.append(gain_map("rcm", "human", x=("force", 0.02, 0.8, 100),
                             y=("k_d", 0.001, 0.999, 91), boundary=False,
                             y_spacing="logit"))
    assert 9100 in rows and 8192 in rows  # one call, against two pieces
    a, b = maps
    assert np.array_equal(a.spectral_radius, b.spectral_radius, equal_nan=True)
    assert np.array_equal(a.stable, b.stable) and np.array_equal(a.proved, b.proved)
    assert a.method == b.method
