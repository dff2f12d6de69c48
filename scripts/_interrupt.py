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
"""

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
