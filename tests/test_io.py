"""analysis.io and the scripts' plumbing in analysis._cli.

Atomic writes (modes, no temporary left on any exit path, never replacing
what is not a regular file), output-path checks, output sets (manifest
last, an advisory lock serialising concurrent commits), signal deferral
and the one-line argument parser.  References: POSIX (a new file's mode is
``0o666 & ~umask``, checked against a file made by ``open()`` here), the
bytes written, and hashlib run here on the files.
"""

import hashlib
import json
import multiprocessing as mp
import os
import signal
import stat
import subprocess
import sys
import threading
import time

import pytest
from _programs import running

from analysis import _cli
from analysis.io import (
    OutputPathError,
    OutputSet,
    Terminated,
    atomic_write,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    critical_section,
    handle_signals,
    read_manifest,
)


@pytest.fixture
def umask022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def _dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


# ------------------------------------------------------------ atomic writes
@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_atomic_write_mode_follows_the_umask(tmp_path, mask, expected):
    old = os.umask(mask)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        with open(tmp_path / "plain.txt", "w") as fh:  # what open() gives
            fh.write("x")
    finally:
        os.umask(old)
    assert _mode(tmp_path / "a.txt") == expected == _mode(tmp_path / "plain.txt")


@pytest.mark.parametrize("exc", [RuntimeError("disk full"), KeyboardInterrupt(),
                                 Terminated()])
def test_atomic_write_removes_its_temporary_on_every_exception(tmp_path, exc):
    target = tmp_path / "f.txt"
    target.write_text("old")

    def boom(fh):
        fh.write(b"partial")
        raise exc

    with pytest.raises(type(exc)):
        atomic_write(target, boom)
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["f.txt"]


def test_a_dead_writers_temporary_is_removed_by_the_next_write(tmp_path):
    # what a SIGKILL leaves: .<name>.tmp-<pid>-<random> of a process now gone
    stale = tmp_path / f".f.png.tmp-{_dead_pid()}-abc123"
    stale.write_bytes(b"")
    alive = tmp_path / f".f.png.tmp-{os.getppid()}-abc123"  # a live writer's
    alive.write_bytes(b"")
    atomic_write(tmp_path / "f.png", lambda fh: fh.write(b"png"))
    assert sorted(os.listdir(tmp_path)) == sorted(["f.png", alive.name])


def test_atomic_write_never_replaces_a_link_a_folder_or_a_fifo(tmp_path):
    target = tmp_path / "target.txt"
    target.write_text("keep")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    (tmp_path / "dir.txt").mkdir()
    os.mkfifo(tmp_path / "fifo.txt")
    for name in ("link.txt", "dir.txt", "fifo.txt"):
        with pytest.raises(OutputPathError, match="only regular files are replaced"):
            atomic_write_text(tmp_path / name, "new")
    assert os.path.islink(link) and target.read_text() == "keep"
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo.txt").st_mode)
    assert not [n for n in os.listdir(tmp_path) if ".tmp-" in n]


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_dev_full_is_never_replaced():
    before = os.lstat("/dev/full")
    with pytest.raises(OutputPathError, match="character device"):
        atomic_write_text("/dev/full", "x")
    with pytest.raises(OutputPathError, match="character device"):
        check_output_file("/dev/full")
    after = os.lstat("/dev/full")
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev


# -------------------------------------------------------------- path checks
def test_check_output_dir_refuses_bad_folders(tmp_path):
    afile = tmp_path / "file"
    afile.write_text("x")
    cases = {
        "": "is empty",
        str(afile): "is a regular file, not a folder",
        str(afile / "sub"): "is a regular file, not a folder",
        str(afile / "a" / "b"): "is a regular file, not a folder",
    }
    if os.path.isdir("/proc/self"):
        cases["/proc/x"] = "cannot create folder '/proc/x'"
    for value, match in cases.items():
        with pytest.raises(OutputPathError, match=match) as exc:
            check_output_dir(value, "--out")
        assert str(exc.value).startswith("--out")
        assert "\n" not in str(exc.value)
    assert afile.read_text() == "x"


def test_check_output_dir_follows_a_folder_link_and_checks_the_files(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "via").symlink_to(real)
    assert check_output_dir(tmp_path / "via") == str(tmp_path / "via")
    (real / "a.png").symlink_to(tmp_path / "elsewhere.png")
    with pytest.raises(OutputPathError, match="a.png' exists and is a symbolic link"):
        check_output_dir(real, files=("a.png",))
    # a missing folder is created, nothing else is left there
    new = tmp_path / "x" / "y"
    check_output_dir(new)
    assert new.is_dir() and os.listdir(new) == []


def test_check_output_file_formats_and_kinds(tmp_path):
    with pytest.raises(OutputPathError) as exc:
        check_output_file(tmp_path / "a.xyz", formats=("png", "pdf"))
    assert "format 'xyz'" in str(exc.value) and "png, pdf" in str(exc.value)
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_file(tmp_path)
    link = tmp_path / "l.png"
    link.symlink_to(tmp_path / "t.png")
    with pytest.raises(OutputPathError, match="symbolic link"):
        check_output_file(link, formats=("png",))
    assert check_output_file(tmp_path / "new" / "a.png", formats=("png",))
    assert os.listdir(tmp_path / "new") == []


# -------------------------------------------------------------- output sets
def _sha(path):
    return hashlib.sha256(open(path, "rb").read()).hexdigest()


def test_output_set_commits_files_then_the_manifest(tmp_path, umask022):
    out = tmp_path / "out"
    with OutputSet(out, "demo", files=("a.txt", "b.bin")) as s:
        s.write_text("a.txt", "alpha\n")
        s.write_bytes("b.bin", b"\x00\x01")
        assert not (out / "a.txt").exists()  # staged only
        assert len([n for n in os.listdir(out) if ".staging-" in n]) == 1
    assert sorted(os.listdir(out)) == ["a.txt", "b.bin", "demo.manifest.json"]
    m = json.loads((out / "demo.manifest.json").read_text())
    assert m["complete"] is True and m["set"] == "demo"
    assert m["files"] == {"a.txt": {"bytes": 6, "sha256": _sha(out / "a.txt")},
                          "b.bin": {"bytes": 2, "sha256": _sha(out / "b.bin")}}
    assert read_manifest(out, "demo") == m
    for name in os.listdir(out):
        assert _mode(out / name) == 0o644
    # a manifest whose file changed size no longer vouches for the set
    (out / "b.bin").write_bytes(b"\x00")
    assert read_manifest(out, "demo") is None


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt, Terminated])
def test_output_set_failure_commits_nothing(tmp_path, exc):
    out = tmp_path / "out"
    with pytest.raises(exc):
        with OutputSet(out, "demo") as s:
            s.write_text("a.txt", "alpha")
            raise exc()
    assert not out.exists()  # it created the folder: removed again
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "a.txt").write_text("old")
    with pytest.raises(exc):
        with OutputSet(keep, "demo") as s:
            s.write_text("a.txt", "new")
            raise exc()
    assert os.listdir(keep) == ["a.txt"] and (keep / "a.txt").read_text() == "old"


def test_output_set_sweeps_a_dead_runs_staging_folder(tmp_path):
    stale = tmp_path / f".demo.staging-{_dead_pid()}-zz"
    stale.mkdir()
    (stale / "a.txt").write_text("half")
    with OutputSet(tmp_path, "demo") as s:
        s.write_text("a.txt", "whole")
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "demo.manifest.json"]


def test_update_text_runs_on_the_committed_file(tmp_path):
    (tmp_path / "README.md").write_text("# t\n\n## other\nkeep\n")
    with OutputSet(tmp_path, "demo") as s:
        s.update_text("README.md", lambda old: old + "## ours\nnew\n")
    assert (tmp_path / "README.md").read_text() == "# t\n\n## other\nkeep\n## ours\nnew\n"


def _commit_loop(folder, ident, n, barrier):
    barrier.wait()
    for k in range(n):
        with OutputSet(folder, "race") as s:
            for name in ("a.txt", "b.txt", "c.txt"):
                s.write_text(name, f"{ident} {k} {name}\n" * (50 + 7 * ident))
                time.sleep(0.001)


def _reader_loop(folder, stop, bad):
    import fcntl

    while not stop.is_set():
        fd = os.open(folder, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)  # a reader that honours the lock
            m = read_manifest(folder, "race")
            if m is not None:
                idents = set()
                for name, e in m["files"].items():
                    data = open(os.path.join(folder, name), "rb").read()
                    if hashlib.sha256(data).hexdigest() != e["sha256"]:
                        bad.value += 1
                    idents.add(data.split(b" ", 1)[0])
                if len(idents) != 1:
                    bad.value += 1
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


def test_concurrent_sets_into_one_folder_never_mix(tmp_path):
    ctx = mp.get_context("fork")
    folder = str(tmp_path)
    barrier = ctx.Barrier(3)
    stop, bad = ctx.Event(), ctx.Value("i", 0)
    writers = [ctx.Process(target=_commit_loop, args=(folder, i, 15, barrier))
               for i in range(3)]
    reader = ctx.Process(target=_reader_loop, args=(folder, stop, bad))
    reader.start()
    for w in writers:
        w.start()
    for w in writers:
        w.join(60)
    stop.set()
    reader.join(10)
    assert [w.exitcode for w in writers] == [0, 0, 0]
    assert bad.value == 0
    m = read_manifest(folder, "race")
    idents = {open(os.path.join(folder, n), "rb").read().split(b" ", 1)[0]
              for n in ("a.txt", "b.txt", "c.txt")}
    assert m is not None and len(idents) == 1
    assert sorted(os.listdir(folder)) == ["a.txt", "b.txt", "c.txt", "race.manifest.json"]


@pytest.mark.slow
def test_a_commit_waits_for_the_folder_lock(tmp_path):
    import fcntl

    ctx = mp.get_context("fork")
    fd = os.open(tmp_path, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)
    p = ctx.Process(target=_commit_loop, args=(str(tmp_path), 1, 1, ctx.Barrier(1)))
    p.start()

    def blocked():
        # the kernel lists a process waiting for a lock as "N: -> FLOCK ... PID"
        with open("/proc/locks") as fh:
            return any("->" in line and "FLOCK" in line and f" {p.pid} " in line
                       for line in fh)

    # until the writer waits for the lock (was: a fixed 1 s), or it is done,
    # or the commit is there (the lock not honoured: the assertion below fails)
    t0 = time.monotonic()
    while not (blocked() or p.exitcode is not None or (tmp_path / "a.txt").exists()):
        assert time.monotonic() - t0 < 30, "the writer neither waited nor committed"
        time.sleep(0.01)
    assert not (tmp_path / "a.txt").exists()  # staged, waiting for the lock
    assert blocked() and p.is_alive()
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)
    p.join(30)
    assert p.exitcode == 0 and (tmp_path / "race.manifest.json").exists()


# ------------------------------------------------------------------ signals
def test_sigterm_is_deferred_inside_a_critical_section():
    seen = []
    with handle_signals():
        with pytest.raises(Terminated):
            with critical_section():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # the handler has run: the signal was deferred
                seen.append("finished")
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
    assert seen == ["finished"]
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


class _SignalsInDel:
    """Sends ``signum`` to this process when it is deleted: the handler then
    runs inside ``__del__``, where Python discards what it raises."""

    def __init__(self, signum):
        self.signum = signum

    def __del__(self):
        signal.raise_signal(self.signum)  # runs the handler here, at once


@pytest.mark.parametrize("signum, exc", [(signal.SIGINT, KeyboardInterrupt),
                                         (signal.SIGTERM, Terminated)])
def test_a_signal_whose_exception_python_discards_is_not_lost(signum, exc, capfd):
    # the failure this guards against: explain_paper.py, signalled while an
    # import under handle_signals ran importlib's module-lock weakref
    # callback, printed "Exception ignored in ... KeyboardInterrupt" and
    # finished with exit 0
    hook = sys.unraisablehook
    with handle_signals():
        with pytest.raises(exc):
            _SignalsInDel(signum)  # deleted at once: the exception is discarded
            t0 = time.monotonic()
            while time.monotonic() - t0 < 5:  # delivered again, outside __del__
                time.sleep(0.001)
        waited = time.monotonic() - t0
    assert waited < 4
    with pytest.raises(exc):  # the block ends before the signal comes again
        with handle_signals():
            _SignalsInDel(signum)
    assert "Exception ignored" not in capfd.readouterr().err
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    assert sys.unraisablehook is hook  # restored


def test_a_resend_handled_inside_the_hook_is_delivered_again(monkeypatch, capfd):
    # seen under load (5 of 30 runs with 4 busy processes on 2 cores): the
    # hook's resend came while the hook was still starting the thread that
    # sends it, its handler raised inside the hook, Python discarded that
    # too, and the signal was lost.  Here the hook's thread start takes 50 ms
    # (the first resend comes after 10 ms, inside the hook)
    start = threading.Thread.start

    def slow_start(self):
        start(self)
        if threading.current_thread() is threading.main_thread():
            time.sleep(0.05)

    monkeypatch.setattr(threading.Thread, "start", slow_start)
    with handle_signals():
        with pytest.raises(KeyboardInterrupt):
            _SignalsInDel(signal.SIGINT)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 5:
                time.sleep(0.001)
        waited = time.monotonic() - t0
    assert waited < 4
    assert "Exception ignored" not in capfd.readouterr().err


def test_other_discarded_exceptions_still_reach_the_previous_hook():
    seen = []

    class _Raises:
        def __del__(self):
            raise ValueError("from __del__")

    old = sys.unraisablehook
    sys.unraisablehook = lambda u: seen.append(type(u.exc_value))
    try:
        with handle_signals():
            _Raises()
    finally:
        sys.unraisablehook = old
    assert seen == [ValueError]


def _mark_and_sleep(path, seconds):
    """A pool task: says it runs (creates ``path``), then sleeps."""
    open(path, "w").close()
    time.sleep(seconds)


def test_worker_pool_kills_its_workers_on_an_exception(tmp_path):
    with pytest.raises(RuntimeError):
        with _cli.worker_pool(2) as pool:
            marks = [tmp_path / f"task{i}" for i in range(2)]
            futures = [pool.submit(_mark_and_sleep, str(m), 60) for m in marks]
            # both workers inside their 60 s task (was: a fixed 0.5 s)
            t0 = time.monotonic()
            while not all(m.exists() for m in marks):
                assert time.monotonic() - t0 < 30, "the tasks did not start"
                time.sleep(0.01)
            pids = [p.pid for p in mp.active_children()]
            raise RuntimeError("stop")
    t0 = time.monotonic()
    assert pids and futures
    for pid in pids:
        while running(pid) and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        assert not running(pid)
    assert time.monotonic() - t0 < 10  # not the 60 s of the tasks


# ------------------------------------------------------------------- parser
def test_parser_reads_negative_numbers_and_errs_on_one_line(capsys):
    p = _cli.Parser(prog="x.py")
    p.add_argument("--k-d", type=float)
    p.add_argument("--n", type=int)
    for text, value in (("-1e-3", -1e-3), ("-2.5E+2", -250.0), ("-.5", -0.5),
                        ("-inf", float("-inf")), ("-7", -7.0)):
        assert p.parse_args(["--k-d", text]).k_d == value
    with pytest.raises(SystemExit) as exc:
        p.parse_args(["--n", "1.5"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err == "x.py: error: argument --n: invalid int value: '1.5' (see --help)\n"
