"""Output files: checked paths, atomic writes, complete sets, signals.

Every file the package writes goes through this module:

* :func:`check_output_dir` and :func:`check_output_file` check an output
  path *before* any computation (a program fails in milliseconds, not
  after minutes of work) and refuse anything that is not a folder, or a
  regular file the program may replace: ``""``, ``/proc/x``, a path under
  a regular file, a device such as ``/dev/full``, a symbolic link;
* :func:`atomic_write` (and :func:`atomic_write_text`,
  :func:`atomic_write_bytes`, :func:`atomic_savefig`) write a temporary
  file in the target's folder and rename it into place, so a reader never
  sees a partial file; the file gets the mode a plain ``open(path, "w")``
  gives (``0o666 & ~umask``: 0644 under umask 022), and the temporary file
  is removed on every exit path (an exception, Ctrl-C, SIGTERM under
  :func:`handle_signals`; after a SIGKILL the next write of the same file
  removes it: its name carries the dead writer's process id);
* :class:`OutputSet` writes the files of one run into a fresh staging
  folder inside the output folder and commits them together under an
  advisory lock (:func:`fcntl.flock` on the output folder), writing the
  set's manifest ``<name>.manifest.json`` last: a set whose manifest is
  missing is incomplete, a manifest lists exactly the files of one run
  (with their sizes and SHA-256), and two runs into one folder never mix
  their files.  A run that fails or is interrupted commits nothing and
  removes its staging folder;
* :func:`handle_signals` turns SIGTERM into a :class:`Terminated`
  exception (SIGINT already raises :class:`KeyboardInterrupt`), so that
  the clean-up above runs; a commit in progress finishes before either
  signal is acted on.

Examples
--------
>>> import os, tempfile
>>> d = tempfile.mkdtemp()
>>> with OutputSet(d, "demo", files=("a.txt",)) as s:
...     _ = s.write_text("a.txt", "hello\\n")
>>> sorted(os.listdir(d))
['a.txt', 'demo.manifest.json']
>>> read_manifest(d, "demo")["files"]["a.txt"]["bytes"]
6
>>> import shutil; shutil.rmtree(d)
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import io as _io
import json
import math
import os
import shutil
import signal
import sys
import stat
import tempfile
import threading

import numpy as np

__all__ = [
    "OutputPathError",
    "Terminated",
    "umask",
    "file_mode",
    "FIGURE_FORMATS",
    "check_output_dir",
    "check_output_file",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_savefig",
    "OutputSet",
    "read_manifest",
    "handle_signals",
    "critical_section",
    "json_safe",
    "dumps",
]

#: Figure formats that matplotlib writes without external tools (no LaTeX:
#: ``pgf`` is left out).
FIGURE_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif",
                  "tiff", "webp")

_TMP_TAG = ".tmp-"        # temporary files: .<name>.tmp-<pid>-<random>
_STAGING_TAG = ".staging-"  # staging folders: .<set>.staging-<pid>-<random>


class OutputPathError(ValueError):
    """An output path that cannot or must not be written (names the option)."""


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM under :func:`handle_signals`.

    A :class:`BaseException`, like :class:`KeyboardInterrupt`, so that
    ``except Exception`` blocks do not swallow it.
    """

    def __init__(self, signum=signal.SIGTERM):
        super().__init__(f"terminated by signal {int(signum)}")
        self.signum = int(signum)


# ------------------------------------------------------------ permissions
def umask():
    """The process umask, read without changing it where Linux allows."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode():
    """Mode of a new file, ``0o666 & ~umask`` (0o644 under umask 022)."""
    return 0o666 & ~umask()


# ------------------------------------------------------------ path checks
def _kind(st):
    mode = st.st_mode
    for test, name in ((stat.S_ISREG, "a regular file"), (stat.S_ISDIR, "a folder"),
                       (stat.S_ISLNK, "a symbolic link"),
                       (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _basic(path, option):
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise OutputPathError(f"{option}={path!r} must be a path")
    path = os.fspath(path)
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if path == "":
        raise OutputPathError(f"{option}='' is empty: give a folder or file name "
                              f"(e.g. {option} out)")
    if "\0" in path:
        raise OutputPathError(f"{option}={path!r} contains a NUL character")
    return path


def _check_replaceable(path, option):
    """``path`` is absent or a regular file (not a link) that may be replaced."""
    try:
        st = os.lstat(path)
    except (FileNotFoundError, NotADirectoryError):
        return  # absent (a parent that is not a folder: the folder check says so)
    except OSError as exc:
        raise OutputPathError(f"{option}: cannot inspect {path!r}: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise OutputPathError(f"{option}: {path!r} exists and is {_kind(st)}; only "
                              f"regular files are replaced")
    if not os.access(path, os.W_OK, follow_symlinks=False):
        if not os.path.lexists(path):
            return  # replaced or removed meanwhile by a concurrent run's commit
        raise OutputPathError(f"{option}: {path!r} is not writable by this user")


def _probe(folder, option):
    """Create and remove a file in ``folder`` (can we write there?)."""
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".probe{_TMP_TAG}{os.getpid()}-")
    except OSError as exc:
        raise OutputPathError(f"{option}: cannot write into {folder!r}: "
                              f"{exc.strerror}") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_dir(path, option="--out", *, files=(), create=True):
    """Check (and create) an output folder before any work.

    Parameters
    ----------
    path : str or os.PathLike
        The folder; a symbolic link to a folder is followed (it is not
        replaced).  Missing parents are created.
    option : str, optional
        The option or argument named in messages.
    files : iterable of str, optional
        Names the program will write into the folder: each must be absent
        or a regular file (not a link, a folder or a device).
    create : bool, optional
        Create the folder if missing (default); otherwise only check that
        it could be created.

    Returns
    -------
    str
        The folder path.

    Raises
    ------
    OutputPathError
        (a ``ValueError``) naming ``option`` and the value: empty, under a
        regular file, an existing non-folder, not creatable or not writable.
    """
    path = _basic(path, option)
    if os.path.lexists(path) and not os.path.isdir(path):
        raise OutputPathError(f"{option}={path!r} exists and is "
                              f"{_kind(os.lstat(path))}, not a folder")
    if not os.path.isdir(path):
        # the nearest existing ancestor must be a folder
        parent = os.path.dirname(os.path.abspath(path))
        while not os.path.lexists(parent):
            parent = os.path.dirname(parent)
        if not os.path.isdir(parent):
            raise OutputPathError(f"{option}={path!r}: {parent!r} is "
                                  f"{_kind(os.stat(parent))}, not a folder")
        if not create:
            _probe(parent, option)
            return path
        try:
            os.makedirs(path, exist_ok=True)
        except OSError as exc:
            raise OutputPathError(f"{option}: cannot create folder {path!r}: "
                                  f"{exc.strerror}") from None
    _probe(path, option)
    for name in files:
        _check_replaceable(os.path.join(path, name), option)
    return path


def check_output_file(path, option="--out", *, formats=None):
    """Check an output file path before any work; its folder is created.

    Parameters
    ----------
    path : str or os.PathLike
        Must be absent or a regular file (never a link, a folder or a
        device such as ``/dev/full``).
    option : str, optional
        The option or argument named in messages.
    formats : sequence of str, optional
        Allowed suffixes without the dot (e.g. :data:`FIGURE_FORMATS`).

    Returns
    -------
    str
        The path.

    Raises
    ------
    OutputPathError
        naming ``option`` and the value.
    """
    path = _basic(path, option)
    if path.endswith(os.sep) or os.path.isdir(path):
        raise OutputPathError(f"{option}={path!r} is a folder; give a file name")
    _check_replaceable(path, option)
    if formats is not None:
        suffix = os.path.splitext(path)[1].lstrip(".").lower()
        if suffix not in formats:
            got = f"format {suffix!r}" if suffix else "no file suffix"
            raise OutputPathError(f"{option}={path!r} has {got}; supported formats: "
                                  f"{', '.join(formats)}")
    folder = os.path.dirname(path) or os.curdir
    label = f"{option}={path!r}: folder"
    check_output_dir(folder, label, create=False)
    check_output_dir(folder, label)
    return path


# ---------------------------------------------------------------- writing
def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _stale(entry, tag):
    """The process id in a temp or staging name, if that process is gone."""
    try:
        pid = int(entry.rsplit(tag, 1)[1].split("-", 1)[0])
    except (IndexError, ValueError):
        return False
    return pid != os.getpid() and not _alive(pid)


def _sweep(folder, pattern, tag):
    """Remove our leftovers matching ``pattern`` whose writer has died."""
    for p in glob.glob(os.path.join(glob.escape(folder), pattern)):
        name = os.path.basename(p)
        if not _stale(name, tag):
            continue
        try:
            st = os.lstat(p)
            if stat.S_ISDIR(st.st_mode):
                shutil.rmtree(p, ignore_errors=True)
            elif stat.S_ISREG(st.st_mode):
                os.unlink(p)
        except OSError:
            pass


def atomic_write(path, write, *, text=False, option="path"):
    """Write a file atomically: ``write(fileobj)`` on a temporary file, then rename.

    The temporary file ``.<name>.tmp-<pid>-<random>`` is in the target's
    folder (same file system, so :func:`os.replace` is atomic), is flushed
    to disk, gets :func:`file_mode` and replaces ``path``; it is removed on
    any exception (also :class:`KeyboardInterrupt` and :class:`Terminated`).
    Leftovers of writers that died (SIGKILL) are removed first.

    Parameters
    ----------
    path : str or os.PathLike
        Target; its folder must exist.  An existing target must be a
        regular file (a link or device is never replaced).
    write : callable
        Called with a binary (or, ``text=True``, UTF-8 text) file object.
    text : bool, optional
    option : str, optional
        Name used in error messages.

    Returns
    -------
    str
        The path written.
    """
    path = _basic(path, option)
    _check_replaceable(path, option)
    folder = os.path.dirname(os.path.abspath(path))
    name = os.path.basename(path)
    _sweep(folder, f".{glob.escape(name)}{_TMP_TAG}*", _TMP_TAG)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}{_TMP_TAG}{os.getpid()}-")
        with (os.fdopen(fd, "w", encoding="utf-8", newline="") if text
              else os.fdopen(fd, "wb")) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())
        with critical_section():
            _check_replaceable(path, option)
            os.replace(tmp, path)
            tmp = None
    finally:
        if tmp is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
    return path


def atomic_write_bytes(path, data, **kw):
    """Write ``data`` (bytes) to ``path`` atomically; returns the path."""
    return atomic_write(path, lambda fh: fh.write(data), **kw)


def atomic_write_text(path, text, **kw):
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return atomic_write(path, lambda fh: fh.write(text), text=True, **kw)


def atomic_savefig(fig, path, **kwargs):
    """``fig.savefig`` to ``path`` atomically, format from the suffix.

    The figure is rendered to memory first, so the temporary file exists
    only for the copy.  A path without a suffix is written as PNG.
    """
    fmt = os.path.splitext(os.fspath(path))[1].lstrip(".").lower() or "png"
    buf = _io.BytesIO()
    fig.savefig(buf, format=fmt, **kwargs)
    return atomic_write_bytes(path, buf.getvalue())


# ------------------------------------------------------------ output sets
def _manifest_name(name):
    return f"{name}.manifest.json"


@contextlib.contextmanager
def _folder_lock(folder):
    """Exclusive advisory lock of ``folder`` (flock on the folder itself)."""
    import fcntl

    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class OutputSet:
    """The files of one run, committed together or not at all.

    Files are written into a fresh staging folder
    ``<folder>/.<name>.staging-<pid>-<random>`` and, when the ``with``
    block ends without an exception, moved into ``folder`` under an
    exclusive advisory lock of the folder: first the old manifest
    ``<name>.manifest.json`` is removed, then every file is renamed into
    place, then the new manifest is written (``{"set", "complete",
    "files": {name: {"bytes", "sha256"}}}``).  A folder without the
    manifest holds an incomplete set; two sets committed into one folder
    at the same time are serialised by the lock.  On an exception
    (including Ctrl-C and :class:`Terminated`) nothing is committed, the
    staging folder is removed, and so is the output folder if this set
    created it and it is still empty.

    Parameters
    ----------
    folder : str or os.PathLike
        Output folder; checked (and created) by :func:`check_output_dir`
        when the set is made, before any work.
    name : str
        Set name (the manifest's stem), e.g. ``"gain_map"``.
    files : iterable of str, optional
        File names the run expects to write, checked up front (each absent
        or a regular file).
    option : str, optional
        The command-line option named in messages (default ``--out``).

    Notes
    -----
    The lock is held only while committing (milliseconds), so concurrent
    runs compute in parallel and the last commit wins as a whole.
    """

    def __init__(self, folder, name, *, files=(), option="--out"):
        self.option = option
        self.name = str(name)
        existed = os.path.isdir(_basic(folder, option))
        self.folder = check_output_dir(folder, option,
                                       files=tuple(files) + (_manifest_name(name),))
        self._created = not existed
        self.staging = None
        self._files = []
        self._updates = []
        self.committed = False

    # -- context
    def __enter__(self):
        _sweep(self.folder, f".{glob.escape(self.name)}{_STAGING_TAG}*", _STAGING_TAG)
        self.staging = tempfile.mkdtemp(
            dir=self.folder, prefix=f".{self.name}{_STAGING_TAG}{os.getpid()}-")
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                self.commit()
        finally:
            self.discard()
        return False

    # -- writing into the staging folder
    def _register(self, filename):
        if self.staging is None:
            raise RuntimeError("OutputSet: use it as a context manager (with ...)")
        filename = os.fspath(filename)
        if os.path.basename(filename) != filename or filename in ("", ".", ".."):
            raise ValueError(f"filename={filename!r} must be a plain file name")
        if filename == _manifest_name(self.name):
            raise ValueError(f"filename={filename!r} is the set's manifest")
        if filename not in self._files:
            self._files.append(filename)
        return os.path.join(self.staging, filename)

    def path(self, filename):
        """Staging path of ``filename``, for code that writes by path."""
        return self._register(filename)

    def final(self, filename):
        """The path ``filename`` will have once committed."""
        return os.path.join(self.folder, os.fspath(filename))

    def write_bytes(self, filename, data):
        """Stage ``data``; returns the final path."""
        atomic_write_bytes(self._register(filename), data)
        return self.final(filename)

    def write_text(self, filename, text):
        """Stage UTF-8 ``text``; returns the final path."""
        atomic_write_text(self._register(filename), text)
        return self.final(filename)

    def savefig(self, filename, fig, **kwargs):
        """Stage ``fig.savefig`` (format from the suffix); returns the final path."""
        atomic_savefig(fig, self._register(filename), **kwargs)
        return self.final(filename)

    def update_text(self, filename, func):
        """Stage ``func(old_text_or_None) -> new_text`` for ``filename``.

        ``func`` runs at commit time under the folder's lock, on the
        committed file's current text, so read-modify-write updates of a
        shared file (a section of a README) from concurrent runs are not
        lost.
        """
        self._register(filename)
        self._updates.append((filename, func))
        return self.final(filename)

    @property
    def files(self):
        """File names staged so far."""
        return tuple(self._files)

    # -- commit
    def commit(self):
        """Move the staged files into the folder, manifest last (see class)."""
        if self.committed:
            return
        missing = [f for f in self._files if not os.path.exists(os.path.join(
            self.staging, f)) and f not in {u[0] for u in self._updates}]
        if missing:
            raise RuntimeError(f"OutputSet {self.name!r}: staged names never written: "
                               f"{', '.join(missing)}")
        with critical_section(), _folder_lock(self.folder):
            for filename, func in self._updates:
                target = self.final(filename)
                _check_replaceable(target, self.option)
                old = None
                if os.path.exists(target):
                    with open(target, encoding="utf-8") as fh:
                        old = fh.read()
                atomic_write_text(os.path.join(self.staging, filename), func(old))
            for f in self._files:
                _check_replaceable(self.final(f), self.option)
            entries = {f: {"bytes": os.path.getsize(os.path.join(self.staging, f)),
                           "sha256": _sha256(os.path.join(self.staging, f))}
                       for f in self._files}
            manifest = self.final(_manifest_name(self.name))
            _check_replaceable(manifest, self.option)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(manifest)           # from here on: incomplete
            for f in self._files:
                os.replace(os.path.join(self.staging, f), self.final(f))
            text = json.dumps({"set": self.name, "complete": True, "files": entries},
                              indent=1, sort_keys=True) + "\n"
            atomic_write_text(manifest, text)  # complete again
            with contextlib.suppress(OSError):
                fd = os.open(self.folder, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
        self.committed = True

    def discard(self):
        """Remove the staging folder (and anything left in it)."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        if self._created and not self.committed:
            with contextlib.suppress(OSError):  # only if still empty
                os.rmdir(self.folder)


def read_manifest(folder, name):
    """The manifest of set ``name`` in ``folder``, or None if the set is incomplete.

    A manifest whose files are missing or differ in size from it also
    gives None.
    """
    path = os.path.join(os.fspath(folder), _manifest_name(name))
    try:
        with open(path, encoding="utf-8") as fh:
            m = json.load(fh)
    except (OSError, ValueError):
        return None
    for f, e in m.get("files", {}).items():
        try:
            if os.path.getsize(os.path.join(os.fspath(folder), f)) != e["bytes"]:
                return None
        except OSError:
            return None
    return m


# ---------------------------------------------------------------- signals
_PENDING = []          # signals that arrived inside a critical section
_CRITICAL = [0]        # nesting depth (main thread)
_SWALLOWED = []        # signals whose exception Python discarded (see below)
_RESEND = []           # the stop event of the thread that delivers them again
_IN_HOOK = [False]     # the main thread runs the unraisable hook (below)
_DELIVERED = [0]       # runs of the handler (main thread)
_LOCK = threading.RLock()  # _RESEND and the resender's sends (re-entrant: a hook in a block end)
#: Seconds before a discarded signal is delivered again.
_RESEND_S = 0.01


def _handler(signum, frame):
    _DELIVERED[0] += 1
    if _CRITICAL[0]:
        _PENDING.append(signum)
        return
    if _IN_HOOK[0]:
        # inside the unraisable hook an exception is discarded too, and the
        # hook is not called for it: the resender delivers it again
        _SWALLOWED.append(signum)
        return
    _SWALLOWED.clear()  # acted on now
    _raise_for(signum)


def _raise_for(signum):
    exc = KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)
    exc._vfstab_signum = int(signum)  # marks it as this module's (_unraisable)
    raise exc


def _resend(stop):
    """Thread body: :data:`_RESEND_S` seconds after a signal was discarded,
    send this process the last discarded signal, and once the main thread's
    handler has run, again while one is still discarded (:func:`_handler`
    empties :data:`_SWALLOWED` when it acts); ends when none is, or when
    ``stop`` is set (the :func:`handle_signals` block ended).  One send per
    run of the handler, so a signal acted on is never sent twice; sending
    again covers a handler that ran where its exception is discarded once
    more (seen under load: it ran inside the unraisable hook, which was still
    starting this thread, and the signal was lost)."""
    while not stop.wait(_RESEND_S):
        with _LOCK:
            if stop.is_set() or not _SWALLOWED:
                if _RESEND and _RESEND[0] is stop:
                    _RESEND.clear()
                return
            seen = _DELIVERED[0]
            os.kill(os.getpid(), _SWALLOWED[-1])
        while _DELIVERED[0] == seen:  # until the main thread's handler has run
            if stop.wait(_RESEND_S):
                return


def _unraisable(previous):
    """A ``sys.unraisablehook`` that gives a discarded signal back.

    A signal whose handler runs while Python executes a weakref callback, a
    ``__del__`` or a garbage-collector callback raises there, and Python
    discards that exception ("Exception ignored in ...", e.g. in
    importlib's module-lock callback during an import): the run would go on
    as if Ctrl-C had not been pressed (seen: ``explain_paper.py`` signalled
    while importing under :func:`handle_signals` finished with exit 0).  The
    hook keeps such a signal of this module's and a thread
    (:func:`_resend`) delivers it again after :data:`_RESEND_S` seconds, by
    then outside the callback, until the main thread acts on it; a signal
    still pending when :func:`handle_signals` ends is raised there.  Any
    other unraisable exception goes to the previous hook.
    """
    def hook(unraisable):
        signum = getattr(unraisable.exc_value, "_vfstab_signum", None)
        if signum is None or threading.current_thread() is not threading.main_thread():
            return previous(unraisable)
        _IN_HOOK[0] = True
        try:
            with _LOCK:
                _SWALLOWED.append(signum)
                if not _RESEND:  # no resender running
                    stop = threading.Event()
                    _RESEND.append(stop)
                    threading.Thread(target=_resend, args=(stop,), daemon=True,
                                     name="vfstab-signal-resend").start()
        finally:
            _IN_HOOK[0] = False
    return hook


@contextlib.contextmanager
def critical_section():
    """Defer SIGINT/SIGTERM (under :func:`handle_signals`) until the block ends.

    Used around renames that must not be cut in half; a signal that came
    in meanwhile is acted on when the block ends.  Outside
    :func:`handle_signals`, or in another thread, it does nothing.
    """
    main = threading.current_thread() is threading.main_thread()
    if main:
        _CRITICAL[0] += 1
    try:
        yield
    finally:
        if main:
            _CRITICAL[0] -= 1
            if not _CRITICAL[0] and _PENDING:
                signum = _PENDING.pop(0)
                _PENDING.clear()
                _SWALLOWED.clear()  # acted on now
                _raise_for(signum)


@contextlib.contextmanager
def handle_signals():
    """SIGTERM raises :class:`Terminated`, SIGINT :class:`KeyboardInterrupt`.

    Both are deferred inside :func:`critical_section`.  A signal whose
    exception Python discards (its handler ran inside a weakref callback,
    a ``__del__`` or a garbage-collector callback, where exceptions are
    "ignored") is delivered again a moment later, or raised when the block
    ends (:func:`_unraisable`).  The previous handlers are restored on
    exit.  Main thread only (elsewhere a no-op).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _handler) for s in (signal.SIGTERM, signal.SIGINT)}
    old_hook = sys.unraisablehook
    sys.unraisablehook = _unraisable(old_hook)
    try:
        yield
    finally:
        try:
            with _LOCK:  # no send after this
                for stop in _RESEND:
                    stop.set()
                _RESEND.clear()
            if _SWALLOWED:
                signum = _SWALLOWED.pop()
                _SWALLOWED.clear()
                _raise_for(signum)
        finally:
            sys.unraisablehook = old_hook
            for s, h in old.items():
                signal.signal(s, h)


# ------------------------------------------------------------------- JSON
def json_safe(obj):
    """Recursively convert to JSON types; inf and nan become None.

    >>> json_safe({"a": float("inf"), "b": (1, 2.5)})
    {'a': None, 'b': [1, 2.5]}
    """
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, complex):
        return [json_safe(obj.real), json_safe(obj.imag)]
    fx = sys.modules.get("models.fixtures.base")
    if fx is not None and isinstance(obj, fx.Fixture):  # a task that is a fixture
        return f"fixture {obj.name}"
    return obj


def dumps(obj, **kw):
    """Strict JSON of :func:`json_safe` ``(obj)`` (one line unless ``indent``)."""
    return json.dumps(json_safe(obj), allow_nan=False, **kw)
