"""Run a program of ``scripts/`` for a test, in this process or in a new one.

:func:`run_program` returns what ``subprocess.run([python, scripts/NAME,
*args], capture_output=True, text=True)`` returns (exit code, stdout,
stderr).  By default the program's ``main(argv)`` runs in this process, from
the folder ``cwd`` with ``pythonpath`` in front of ``sys.path`` (what a new
interpreter started there with that ``PYTHONPATH`` runs, without its start:
0.4-0.7 s of CPU a call, measured); an exception that would be a traceback
fails the test.  ``process=True`` starts a real interpreter, for the tests
whose point is the program's start (its imports, the module search of a new
process, signals): every program keeps at least one such test.
"""

import contextlib
import functools
import importlib.util
import io
import os
import subprocess
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))

__all__ = ["ROOT", "program", "run_program", "running"]


@functools.lru_cache(maxsize=None)
def program(script):
    """The module of ``scripts/SCRIPT`` (loaded once per worker)."""
    spec = importlib.util.spec_from_file_location(
        f"_program_{script[:-3]}", os.path.join(ROOT, "scripts", script))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _under(mod, folders):
    path = getattr(mod, "__file__", None)
    if not path:
        return False
    path = os.path.abspath(path)
    return any(path.startswith(f + os.sep) for f in folders)


def run_program(script, *args, cwd=None, pythonpath=(), process=False, timeout=600):
    """``python scripts/SCRIPT ARGS`` run from ``cwd`` (default: this
    process's folder): a ``subprocess.CompletedProcess`` with the exit code,
    stdout and stderr.  See the module docstring."""
    args = [str(a) for a in args]
    path = os.path.join(ROOT, "scripts", script)
    if process:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join((ROOT,) + tuple(pythonpath)),
                   MPLBACKEND="Agg")
        return subprocess.run([sys.executable, path, *args], capture_output=True,
                              text=True, timeout=timeout, cwd=cwd, env=env)
    extra = [os.path.abspath(p) for p in pythonpath]
    before = set(sys.modules)
    old_cwd, old_path, old_argv = os.getcwd(), list(sys.path), sys.argv
    out, err = io.StringIO(), io.StringIO()
    try:
        if cwd is not None:
            os.chdir(cwd)
        sys.path[:0] = extra
        sys.argv = [path, *args]
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = program(script).main(list(args))
            except SystemExit as exc:
                rc = exc.code
    finally:
        os.chdir(old_cwd)
        sys.path[:] = old_path
        sys.argv = old_argv
        # modules imported from the extra folders (a user's fixture module):
        # a later call with another folder must import its own
        for name in set(sys.modules) - before:
            if _under(sys.modules[name], extra):
                del sys.modules[name]
    if isinstance(rc, str):  # sys.exit("message"): printed, exit 1
        err.write(rc + "\n")
        rc = 1
    return subprocess.CompletedProcess([path, *args], 0 if rc is None else rc,
                                       out.getvalue(), err.getvalue())


def running(pid):
    """Process ``pid`` is alive and not a zombie (Linux ``/proc``; an
    orphan's zombie may wait for a reaper)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False
