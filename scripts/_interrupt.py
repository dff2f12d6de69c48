"""Ctrl-C while a script is still importing: one line on stderr, exit 130.

Imported first by every script run as a program (``if __name__ ==
"__main__": import _interrupt``), before numpy and the package load (1-2 s
in which nothing has been written yet).  Standard library only.  Once
``main`` runs, :func:`analysis._cli.run_main` takes over SIGINT and SIGTERM
(clean-up of temporary files, output sets and worker processes).

Being first, it also sets one BLAS thread (``OPENBLAS_NUM_THREADS`` and
``OMP_NUM_THREADS``; a value set by the user wins) before numpy loads: the
programs' linear algebra is on many small matrices, where a second OpenBLAS
thread on a busy 2-core machine only adds contention (``validate.py``:
the crossing-pencil ``eigvals`` and ``svd`` of its boundaries took 50 s wall
of 167 s at load 15 with the default threads).

And at the exit it freezes the garbage collector's objects (``gc.freeze``,
the last of the exit handlers: registered first, run last, after those of
multiprocessing, concurrent.futures and weakref.finalize).  The
interpreter's final collections then skip the million objects of numpy,
scipy, the package (and sympy, control when loaded), which they would only
walk: the time from the end of ``main`` to the exit of the process was
0.13-0.24 s for ``stable_kd.py --task path --user human``, 0.16-0.22 s for
``check_margins.py designs/paper.toml`` and 0.39-0.43 s for a ``gain_map.py``
run, against 0.02-0.04 s frozen (load 7).  Nothing the programs write waits
for those collections: their files are written and closed (atomically) in
``main``, and the interpreter flushes stdout and stderr itself.
"""

import atexit
import gc
import os
import signal
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


def _interrupted(signum, frame):
    sys.stderr.write(f"{os.path.basename(sys.argv[0])}: interrupted (SIGINT); exit 130\n")
    sys.stderr.flush()
    os._exit(130)


signal.signal(signal.SIGINT, _interrupted)
atexit.register(gc.freeze)
