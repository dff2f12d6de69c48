"""The command lines under faults: signals, concurrent runs, bad --out values.

Issue 11: SIGTERM to ``gain_map.py`` left its pool workers running and
writing into ``--out`` after the parent died; Ctrl-C printed tracebacks;
two runs into one ``--out`` mixed their files; bad ``--out`` values failed
only after the computation, replaced ``/dev/full`` or a symbolic link.
Signals and concurrent runs are real subprocesses (``/proc`` tells which
workers are alive); the ``--out`` checks run in-process with the
computation replaced by a function that fails the test if it is reached.
"""

import json
import os
import signal
import stat
import subprocess
import sys
import time

import pytest
from _programs import program, run_program, running

from analysis.io import read_manifest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = sys.executable
ENV = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
pytestmark = pytest.mark.skipif(not os.path.isdir("/proc/self/task"),
                                reason="needs Linux /proc")


def _script(name):
    return os.path.join(ROOT, "scripts", f"{name}.py")


def _children(pid):
    kids = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as fh:
                kids += [int(k) for k in fh.read().split()]
        except FileNotFoundError:
            pass
    return kids


def _catches_sigterm(pid):
    """True once the program is in main (run_main installs a SIGTERM handler)."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    return False


def _loaded(pid, name):
    """A shared object whose path contains ``name`` is mapped into ``pid``."""
    try:
        with open(f"/proc/{pid}/maps") as fh:
            return name in fh.read()
    except (FileNotFoundError, ProcessLookupError):
        return False


def _cpu_s(pid):
    """User + system CPU seconds of ``pid`` so far (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().decode(errors="replace")
    except (FileNotFoundError, ProcessLookupError):
        return ""


def _run_alive(out):
    """The live processes (not zombies) whose command line names ``out``:
    the program and every process it forked (pool workers, replacements of
    dead ones: a fork keeps the command line), wherever they were
    re-parented.  None of them left: nothing can write into ``out`` any
    more, so its listing is final."""
    me = str(os.getpid())
    return [int(d) for d in os.listdir("/proc") if d.isdigit() and d != me
            and str(out) in _cmdline(d) and running(int(d))]


def _wait_for(cond, timeout, what):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _listing(folder):
    return sorted(os.listdir(folder)) if os.path.isdir(folder) else None


def _start_gain_map(out):
    # two maps (path/perfect, path/human) on two workers, 200 x 200 each:
    # tens of seconds of work; killed within a second of the workers' start
    p = subprocess.Popen([PY, _script("gain_map"), "--task", "path", "--out", str(out),
                          "--workers", "2"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT)
    def computing():
        # the map workers run once the output set's staging folder exists
        # (before it, a pool may still be filling the derivation cache)
        names = _listing(out) or []
        return (any(n.startswith(".gain_map.staging-") for n in names)
                and len(_children(p.pid)) >= 2)

    try:
        _wait_for(computing, 120, "two map workers")
    except BaseException:
        p.kill()
        p.wait()
        raise
    kids = _children(p.pid)
    # the workers are forks of the program: the scan of _run_alive sees them
    assert all(str(out) in _cmdline(k) for k in kids), [_cmdline(k) for k in kids]
    # signalled while every worker computes its map (each has used 50 ms of
    # CPU; a map takes over a second)
    _wait_for(lambda: all(_cpu_s(k) >= 0.05 for k in kids), 60,
              "every map worker to compute")
    assert p.poll() is None, "finished before the signal: make the run longer"
    return p, kids


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "terminated"),
                                             (signal.SIGINT, 130, "interrupted")])
@pytest.mark.slow
def test_gain_map_signal_takes_the_workers_down_and_writes_nothing(tmp_path, sig, code,
                                                                   word):
    out = tmp_path / "out"
    p, kids = _start_gain_map(out)
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == code, stderr
    assert stderr.splitlines() == [f"gain_map.py: {word} (signal {int(sig)}); exit {code}"
                                   if sig == signal.SIGTERM else
                                   f"gain_map.py: {word} (SIGINT); exit {code}"], stderr
    assert stdout == ""
    _wait_for(lambda: not any(running(k) for k in kids), 10, "the workers to die")
    # nothing may appear after the parent's end: no process of the run is
    # left that could write (was: a 1 s window)
    _wait_for(lambda: not _run_alive(out), 10, "every process of the run to end")
    assert _listing(out) is None, _listing(out)  # the folder it created is gone again


@pytest.mark.slow
def test_gain_map_sigkill_workers_die_with_the_parent_and_a_rerun_cleans_up(tmp_path):
    out = tmp_path / "out"
    p, kids = _start_gain_map(out)
    p.kill()
    p.communicate(timeout=30)
    # PR_SET_PDEATHSIG: no handler ran in the parent, yet the workers die
    _wait_for(lambda: not any(running(k) for k in kids), 10, "the workers to die")
    _wait_for(lambda: not _run_alive(out), 10, "every process of the run to end")
    left = _listing(out)
    assert len(left) == 1 and left[0].startswith(".gain_map.staging-")  # marked
    # the rerun: gain_map.py's main() in this process (tests/_programs.py;
    # its cleanup of the dead run's staging folder is the program's, not the
    # interpreter's: 0.5-0.7 s of a new interpreter's start saved)
    r = run_program("gain_map.py", "--task", "rcm", "--user", "perfect",
                    "--x", "force", "0.1", "0.3", "3", "--y", "k_d", "0", "0.9", "3",
                    "--out", str(out), cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert _listing(out) == ["gain_map.manifest.json", "gain_map_rcm_perfect.csv",
                             "gain_map_rcm_perfect.png",
                             "gain_map_rcm_perfect_boundary.json"]


@pytest.mark.slow
def test_two_gain_map_runs_into_one_out_do_not_mix(tmp_path):
    out = tmp_path / "out"
    runs = []
    for lo, hi in (("0.1", "0.3"), ("0.2", "0.5")):
        runs.append(subprocess.Popen(
            [PY, _script("gain_map"), "--task", "rcm", "--user", "perfect", "--x", "force",
             lo, hi, "4", "--y", "k_d", "0", "0.9", "4", "--out", str(out), "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT))
    results = [(r.communicate(timeout=180), r.returncode) for r in runs]
    for (stdout, stderr), rc in results:
        assert rc == 0, stderr
    m = read_manifest(out, "gain_map")
    assert m is not None and sorted(m["files"]) == [
        "gain_map_rcm_perfect.csv", "gain_map_rcm_perfect.png",
        "gain_map_rcm_perfect_boundary.json"]
    import hashlib

    for name, e in m["files"].items():  # the files are the manifest's run's
        assert hashlib.sha256((out / name).read_bytes()).hexdigest() == e["sha256"]
    # and the CSV and the JSON come from the same run (the x axis differs)
    xs_json = [b["x"] for b in json.loads(
        (out / "gain_map_rcm_perfect_boundary.json").read_text())["boundary"]]
    rows = (out / "gain_map_rcm_perfect.csv").read_text().splitlines()[1:]
    xs_csv = sorted({float(r.split(",")[0]) for r in rows})
    assert xs_csv == pytest.approx(xs_json, rel=1e-12)
    assert xs_json[0] in (0.1, 0.2)
    assert not [n for n in os.listdir(out) if n.startswith(".")]


# ------------------------------------------------------ Ctrl-C everywhere
LONG = {
    "validate": ["--grid", "full"],
    "reproduce_paper": [],
    "explain_paper": [],
    "check_margins": [os.path.join(ROOT, "designs", "paper.toml")],
    "simulate": ["--task", "rcm", "--user", "human", "--k-d", "0.08", "--c-tau", "0.3",
                 "--revolutions", "100"],
    "bench": ["--map-n", "400"],
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(LONG))
def test_ctrl_c_prints_one_line_and_exits_130(tmp_path, name):
    argv = [PY, _script(name)] + LONG[name]
    if name in ("validate", "reproduce_paper", "explain_paper"):
        argv += ["--out", str(tmp_path / "out")]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=ENV, cwd=tmp_path)
    try:
        _wait_for(lambda: _catches_sigterm(p.pid), 120, "main to start")
        # signalled once main has worked for 0.1 s of CPU (was: 0.5 s of
        # wall, which under load could still be the argument parsing)
        cpu0 = _cpu_s(p.pid)
        _wait_for(lambda: p.poll() is not None or _cpu_s(p.pid) >= cpu0 + 0.1, 120,
                  "main to work")
        assert p.poll() is None, "finished before the signal: make the run longer"
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, stderr
    assert stderr.splitlines()[-1] == f"{name}.py: interrupted (SIGINT); exit 130"
    assert "Traceback" not in stderr
    assert _listing(tmp_path / "out") in (None, [])


# --------------------------------------------------------------- bad --out
def _afile(tmp_path):
    f = tmp_path / "afile"
    f.write_text("keep")
    return f


def _bad_outs(tmp_path):
    f = _afile(tmp_path)
    link = tmp_path / "link"
    link.symlink_to(f)
    vals = {"empty": "", "under a file": str(f / "x"), "a file": str(f),
            "a link to a file": str(link), "/dev/full": "/dev/full"}
    if os.path.isdir("/proc/self"):
        vals["/proc/x"] = "/proc/x"
    return vals


def _never(*args, **kwargs):
    raise AssertionError("computation started before the --out check")


# script -> (argv, names the check must come before)
OUT_DIR_SCRIPTS = {
    "gain_map": (["--task", "rcm", "--user", "perfect", "--x", "force", "0.1", "0.3", "3",
                  "--y", "k_d", "0", "0.9", "3"], ("progress_bar", "worker_pool")),
    "validate": (["--grid", "coarse"], ("validation_cases", "progress_bar")),
    "explain_paper": ([], ("_explain", "progress_bar")),
    "reproduce_paper": ([], ("paper_rcm_runs", "paper_path_trials")),
}


@pytest.mark.parametrize("name", sorted(OUT_DIR_SCRIPTS))
def test_bad_out_folders_are_refused_before_any_work(tmp_path, name, monkeypatch, capsys):
    argv, compute = OUT_DIR_SCRIPTS[name]
    mod = program(f"{name}.py")
    for attr in compute:
        monkeypatch.setattr(mod, attr, _never)
    full_before = os.lstat("/dev/full") if os.path.exists("/dev/full") else None
    for label, value in _bad_outs(tmp_path).items():
        with pytest.raises(SystemExit) as exc:
            mod.main(argv + ["--out", value])
        assert exc.value.code == 2, label
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err, (label, err)
    assert (tmp_path / "afile").read_text() == "keep"
    assert os.path.islink(tmp_path / "link")
    if full_before is not None:
        assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)
    assert sorted(os.listdir(tmp_path)) == ["afile", "link"]


def test_root_locus_bad_out_files_are_refused_before_any_work(tmp_path, monkeypatch,
                                                              capsys):
    mod = program("root_locus.py")
    monkeypatch.setattr(mod, "kd_root_locus", _never)
    vals = _bad_outs(tmp_path)
    vals.update({"unknown format": str(tmp_path / "a.xyz"), "a folder": str(tmp_path),
                 "no suffix": str(tmp_path / "plain")})
    for label, value in vals.items():
        with pytest.raises(SystemExit) as exc:
            mod.main(["--task", "rcm", "--user", "perfect", "--out", value])
        assert exc.value.code == 2, label
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--out" in err, (label, err)
        if label == "unknown format":
            assert "'xyz'" in err and "png, pdf, svg" in err
    assert sorted(os.listdir(tmp_path)) == ["afile", "link"]


def test_written_files_have_the_umask_mode(tmp_path, capsys):
    old = os.umask(0o022)
    try:
        assert program("root_locus.py").main(["--task", "rcm", "--user", "perfect", "--n", "20",
                                         "--out", str(tmp_path / "rl.png")]) == 0
        assert program("gain_map.py").main(["--task", "rcm", "--user", "perfect", "--x",
                                       "force", "0.1", "0.3", "3", "--y", "k_d", "0",
                                       "0.9", "3", "--out", str(tmp_path / "gm")]) == 0
    finally:
        os.umask(old)
    files = [tmp_path / "rl.png"] + sorted((tmp_path / "gm").iterdir())
    assert len(files) == 5
    assert {stat.S_IMODE(os.stat(f).st_mode) for f in files} == {0o644}


# ------------------------------------------------------- argument handling
ALL = ("bench", "check_margins", "explain_paper", "gain_map", "margins",
       "recommend", "reproduce_paper", "root_locus", "simulate", "stable_kd", "validate")


@pytest.mark.parametrize("name", ALL)
def test_argparse_errors_are_one_line(name, capsys):
    # argparse printed its whole usage block before the error line
    with pytest.raises(SystemExit) as exc:
        program(f"{name}.py").main(["--no-such-option", "3"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{name}.py: error: ")
    # the programs with required options name them, the others the bad option
    assert ("--no-such-option" in err) != ("arguments are required" in err)


@pytest.mark.parametrize("name, argv, needle", [
    ("margins", ["--task", "path", "--user", "human", "--k-d", "-1e-3"],
     "--k-d: k_d=-0.001 is outside [0, 1)"),
    ("stable_kd", ["--task", "path", "--user", "human", "--c-tau", "-2.5e-1"],
     "--c-tau: c_tau=-0.25 is outside [0, 1]"),
    ("simulate", ["--task", "path", "--user", "human", "--k-d", "-1e-3", "--c-tau", "0.3"],
     "--k-d: k_d=-0.001 is outside [0, 1)"),
    ("simulate", ["--task", "path", "--user", "human", "--k-d", "0.08", "--c-tau", "0.3",
                  "--joint-hold", "twist"], "--joint-hold: joint_hold='twist' is only"),
    ("simulate", ["--task", "path", "--user", "human", "--k-d", "0.08", "--c-tau", "0.3",
                  "--sensor-noise", "-1"], "sensor_noise=-1 is outside [0, inf) m "),
    ("simulate", ["--task", "rcm", "--user", "human", "--k-d", "0.08", "--c-tau", "0.3",
                  "--divergence-bound", "-1"], "divergence_bound=-1 is outside (0, inf) rad "),
    ("simulate", ["--task", "rcm", "--user", "human", "--k-d", "0.08", "--c-tau", "0.3",
                  "--revolutions", "-1"], "revolutions=-1 is outside (0, inf) (see"),
])
def test_negative_values_joint_hold_and_units(name, argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        program(f"{name}.py").main(argv + (["--no-progress"] if name == "simulate" else []))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_gain_map_method_that_does_not_apply_is_refused_up_front(tmp_path, capsys,
                                                                 monkeypatch):
    # issue 11: --method polynomial on path/human crashed after writing the
    # other maps.  The library now has the closed form there; a method the
    # library refuses for a map (stood in for by a wrapper that refuses
    # polynomial on path/human) is still refused before any work, naming --method
    mod = program("gain_map.py")
    real = mod.gain_map

    def refusing(task, user, **kw):
        if kw.get("method") == "polynomial" and user == "human":
            raise ValueError("method='structure' has no closed form for user='human'")
        return real(task, user, **kw)

    monkeypatch.setattr(mod, "gain_map", refusing)
    monkeypatch.setattr(mod, "progress_bar", _never)
    with pytest.raises(SystemExit) as exc:
        mod.main(["--task", "path", "--method", "polynomial", "--out", str(tmp_path / "o"),
                  "--workers", "1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--method='polynomial' does not apply to path/human" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name", ["gain_map", "margins", "validate"])
def test_ctrl_c_while_importing_prints_one_line_and_exits_130(tmp_path, name):
    # before main: scripts/_interrupt.py's handler (numpy and the package take
    # 1-2 s to import)
    p = subprocess.Popen([PY, _script(name), "--help"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path)
    try:
        # numpy's core loaded: the script's first line (the handler) has run
        _wait_for(lambda: p.poll() is not None or _loaded(p.pid, "_multiarray_umath"),
                  60, "numpy to load")
        if p.poll() is not None or _catches_sigterm(p.pid):
            pytest.skip("imports finished before the signal")
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, stderr
    assert stderr == f"{name}.py: interrupted (SIGINT); exit 130\n"
