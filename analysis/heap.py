"""Keep freed heap memory in the process (glibc's malloc): the programs' setting.

Why
    glibc's ``free`` hands the top of its heap back to the kernel once more
    than ``M_TRIM_THRESHOLD`` of it is free, and by default it raises that
    threshold to twice the largest ``mmap``-ed block freed so far (at most
    64 MB; ``M_MMAP_THRESHOLD``, the size from which a block is ``mmap``-ed,
    follows the same block, at most 32 MB).  The README main job's rcm/human
    map (``analysis.gainmap.gain_map``, 200 x 200 cells, the human operator)
    has a largest array of 1.28 MB (its (40 000, 4) coefficient block), so the
    threshold stays near 2.6 MB, while its numpy temporaries peak near 9.7 MB
    above the process's baseline: each map returns about 3.5 MB to the kernel
    several times and faults it in again, 1 800-2 640 minor page faults a map,
    2-3 us each on the 2026-12-18 AMD EPYC machine (4-8 ms of a 32-40 ms map).
    Maps with a larger block (path/human's 5 MB) never trim.  The answers do
    not depend on it: only where the memory comes from.

What
    :func:`keep_freed_heap` fixes both thresholds with ``mallopt``:
    ``M_MMAP_THRESHOLD`` 32 MB (glibc's largest) and ``M_TRIM_THRESHOLD``
    64 MB.  Fixed thresholds also end glibc's dynamic adjustment for the rest
    of the process.  Cost: up to 64 MB of freed memory stays in the process
    (resident once touched), and blocks of up to 32 MB come from the heap
    instead of their own mappings.

Who calls it
    The programs, never the library's functions: the setting is process-wide
    (every library and thread of the process shares the allocator), so a
    library function has no business changing it.
    :func:`analysis._cli.run_main` calls it before every ``scripts/*.py``
    program's ``main`` (the README main job ``scripts/gain_map.py`` included;
    its forked workers inherit it), and ``scripts/bench.py`` records it in its
    JSON (``heap``).  A library user who wants the same calls
    ``analysis.heap.keep_freed_heap()`` once at the start of the program, or
    sets the environment variables ``MALLOC_MMAP_THRESHOLD_=33554432
    MALLOC_TRIM_THRESHOLD_=67108864`` before Python starts (glibc reads them at
    its first allocation).

    The map's first pass (:mod:`analysis.polynodes`) takes its whole chunk in
    one call where :func:`kept` (5x fewer numpy calls), in 8 192-row pieces
    otherwise (without the setting the larger temporaries fault more): the
    same results either way.

Switch
    ``VFSTAB_KEEP_HEAP=0`` in the environment turns it off (the programs then
    run on glibc's defaults, like a library user).  Off Linux, or on a C
    library other than glibc (musl, macOS, Windows), it does nothing.
"""

from __future__ import annotations

import os
import sys

__all__ = ["keep_freed_heap", "kept", "heap_setting", "ENV_SWITCH", "MMAP_THRESHOLD",
           "TRIM_THRESHOLD"]

#: The environment variable that turns the setting off (value ``0``).
ENV_SWITCH = "VFSTAB_KEEP_HEAP"
#: The programs' ``M_MMAP_THRESHOLD`` (bytes): glibc's largest on 64-bit Linux.
MMAP_THRESHOLD = 32 << 20
#: The programs' ``M_TRIM_THRESHOLD`` (bytes).
TRIM_THRESHOLD = 64 << 20
_MMAP_MAX = 32 << 20  # glibc's HEAP_MAX-based bound of M_MMAP_THRESHOLD (64-bit)
_INT_MAX = 2**31 - 1  # mallopt takes a C int

# mallopt's parameter numbers (glibc malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3

_applied = None  # the thresholds set in this process (dict), or None
_why_not = "not requested"  # why not, while _applied is None


def _glibc():
    """glibc's version string, or None (another C library or platform)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        v = os.confstr("CS_GNU_LIBC_VERSION")
    except (ValueError, OSError, AttributeError):
        return None
    return v if v and v.startswith("glibc") else None


def _check(name, value, hi):
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= hi:
        raise ValueError(f"{name}={value!r} is outside the allowed range: an int in "
                         f"[0, {hi}] bytes")
    return value


def keep_freed_heap(mmap_threshold=MMAP_THRESHOLD, trim_threshold=TRIM_THRESHOLD):
    """Fix glibc's ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD`` (module docstring).

    Parameters
    ----------
    mmap_threshold : int, optional
        Bytes from which a block gets its own mapping, in [0, 33554432]
        (glibc's largest on 64-bit); default 32 MB.
    trim_threshold : int, optional
        Free bytes at the top of the heap above which glibc returns them to
        the kernel, in [0, 2147483647]; default 64 MB.

    Returns
    -------
    bool
        True where set (Linux with glibc, ``VFSTAB_KEEP_HEAP`` not ``0``);
        :func:`heap_setting` says what and, when False, why not.

    Raises
    ------
    ValueError
        A threshold that is not an int in its range (named in the message).

    Notes
    -----
    Process-wide and not undone: glibc's dynamic thresholds do not come back
    in this process.  Call it from a program's start, never from a library
    function.
    """
    global _applied, _why_not
    _check("mmap_threshold", mmap_threshold, _MMAP_MAX)
    _check("trim_threshold", trim_threshold, _INT_MAX)
    if os.environ.get(ENV_SWITCH, "") == "0":
        _why_not = f"off: {ENV_SWITCH}=0"
        return False
    libc = _glibc()
    if libc is None:
        _why_not = f"not glibc ({sys.platform})"
        return False
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        _why_not = f"{libc}: mallopt not found"
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    ok = (mallopt(_M_MMAP_THRESHOLD, mmap_threshold) == 1
          and mallopt(_M_TRIM_THRESHOLD, trim_threshold) == 1)
    if not ok:
        _why_not = f"{libc}: mallopt refused"
        return False
    _applied = {"mmap_threshold": mmap_threshold, "trim_threshold": trim_threshold,
                "libc": libc}
    return True


def kept():
    """True when :func:`keep_freed_heap` made its setting in this process."""
    return _applied is not None


def heap_setting():
    """What this process runs with, for a program's JSON (``scripts/bench.py``'s ``heap``).

    ``kept``: True when :func:`keep_freed_heap` set the thresholds here
    (``mmap_threshold``, ``trim_threshold`` in bytes, ``libc``), else
    ``reason``; ``malloc_env``: glibc's ``MALLOC_*`` variables in the
    environment (they set the same thresholds before Python starts).
    """
    env = {k: v for k, v in sorted(os.environ.items()) if k.startswith("MALLOC_")}
    if _applied is not None:
        out = {"kept": True, **_applied, "by": "analysis.heap.keep_freed_heap"}
    else:
        out = {"kept": False, "reason": _why_not}
    out["switch"] = f"{ENV_SWITCH}=0 turns it off"
    out["malloc_env"] = env
    return out
