"""Ctrl-C while a script is still importing: one line on stderr, exit 130.

Imported first by every script run as a program (``if __name__ ==
"__main__": import _interrupt``), before numpy and the package load (1-2 s
in which nothing has been written yet).  Standard library only.  Once
``main`` runs, :func:`analysis._cli.run_main` takes over SIGINT and SIGTERM
(clean-up of temporary files, output sets and worker processes).
"""

import os
import signal
import sys


def _interrupted(signum, frame):
    sys.stderr.write(f"{os.path.basename(sys.argv[0])}: interrupted (SIGINT); exit 130\n")
    sys.stderr.flush()
    os._exit(130)


signal.signal(signal.SIGINT, _interrupted)
