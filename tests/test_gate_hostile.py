"""The margin gate's exit codes under hostile input (issue 11).

``scripts/check_margins.py`` must exit 1 only for a design that was
evaluated and failed: invalid input is 2 (with a one-line message naming the
problem, never a traceback), an internal error 3.  The FIFO and the deeply
nested file run the script in a new interpreter, as a CI job would (a read
that blocks, or a crash of the interpreter's stack, would otherwise take the
test process down): the two in parallel, while the other hostile files run
the script's ``main(argv)`` in this process (tests/_programs.py: 0.15-0.2 s
of CPU a start saved; an exception that would be a traceback fails the
test), as do the report-forging names and the patched internal errors.
"""

import os
import subprocess
import sys

import pytest
from _programs import program, run_program

from analysis import gate
from symbolic.timing import MAX_LOOP_ORDER

ROOT = os.path.join(os.path.dirname(__file__), os.pardir)
SCRIPT = os.path.join(ROOT, "scripts", "check_margins.py")

_DESIGN = '[[design]]\nname = "{name}"\ntask = "path"\nuser = "human"\n{extra}\n'


def _ten_megabytes():
    return "".join(_DESIGN.format(name=f"d{i}", extra="k_d = 0.08")
                   for i in range(180_000)).encode()


# name -> (file content as bytes, a function that makes them, or "fifo";
# expected exit; text in stderr).  The 12 MB file is made by the module's
# fixture, not at import: every worker imports this file while collecting
# (0.19 s of CPU and 12 MB kept for the run, measured), one runs it.
HOSTILE = {
    "binary": (b"\xff\xfe\x00\x01bad", 2, "not UTF-8 text (byte 0xff at offset 0"),
    "nested_100000_deep": (("a = " + "[" * 100_000 + "]" * 100_000).encode(), 2,
                           "nested too deeply"),
    "human_delay_1e6": (_DESIGN.format(name="x", extra="human_delay = 1e6").encode(),
                        2, "key 'human_delay': human_delay=1e+06 s is 300000000 ticks"),
    # 3000 ticks of the paper's 300 Hz servo (issue 11: 1.5 GB before the cap)
    "human_delay_10": (_DESIGN.format(name="x", extra="human_delay = 10.0").encode(),
                       2, f"at most {MAX_LOOP_ORDER}"),
    "arm_stiffness_1e300": (_DESIGN.format(name="x", extra="arm_stiffness = 1e300").encode(),
                            2, "key 'arm_stiffness': arm_stiffness=1e+300 N/m"),
    "fifo": ("fifo", 2, "is a FIFO, not a regular file"),
    # 10 MB of designs (the 178 000): refused by size before parsing
    "ten_megabytes": (_ten_megabytes, 2, f"larger than {gate.MAX_FILE_BYTES} bytes"),
    "too_many_designs": ("".join(_DESIGN.format(name=f"d{i}", extra="")
                                 for i in range(gate.MAX_DESIGNS + 1)).encode(), 2,
                         f"{gate.MAX_DESIGNS + 1} designs (allowed: at most "
                         f"{gate.MAX_DESIGNS}"),
    "not_toml": (b"[[design]\nname = 1\n", 2, "invalid TOML"),
    "nul_in_text": (b'[[design]]\nname = "a\x00"\n', 2, "invalid TOML"),
}


#: The hostile files run in a new interpreter (the others in this process).
IN_PROCESS_UNSAFE = ("fifo", "nested_100000_deep")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    procs, paths = {}, {}
    env = dict(os.environ, PYTHONPATH=os.path.abspath(ROOT))
    for name, (content, _, _) in HOSTILE.items():
        path = paths[name] = folder / f"{name}.toml"
        if content == "fifo":
            os.mkfifo(path)  # nobody ever writes to it: a blocking read hangs
        else:
            path.write_bytes(content() if callable(content) else content)
        if name in IN_PROCESS_UNSAFE:
            procs[name] = subprocess.Popen([sys.executable, SCRIPT, str(path)],
                                           stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                           text=True, env=env)
    out = {}
    for name in HOSTILE:  # while the new interpreters start
        if name not in procs:
            r = run_program("check_margins.py", str(paths[name]))
            out[name] = (r.returncode, r.stdout, r.stderr)
    for name, p in procs.items():
        try:
            stdout, stderr = p.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            p.kill()
            stdout, stderr = p.communicate()
            out[name] = ("timeout", stdout, stderr)
            continue
        out[name] = (p.returncode, stdout, stderr)
    return out


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_file_exits_2_with_one_line(runs, name):
    rc, stdout, stderr = runs[name]
    _, want_rc, want_text = HOSTILE[name]
    assert rc == want_rc, (rc, stderr[-500:])
    assert "Traceback" not in stderr
    assert want_text in stderr
    error_lines = [ln for ln in stderr.splitlines() if "error:" in ln]
    assert len(error_lines) == 1 and error_lines[0].startswith("check_margins.py: error:")
    assert stdout == ""  # no report for a file that was not evaluated


def test_name_with_newline_and_nul_cannot_forge_report_lines(tmp_path):
    # path/perfect at k_d 0.5 is unstable (gain margin 0.24 < 1: the Jury
    # bound T a < sqrt(26) - 5 of tests/test_gate.py), so the design is
    # evaluated and fails: exit 1, the only case that may give 1.
    p = tmp_path / "names.toml"
    p.write_text('[[design]]\nname = "x\\nok: PASS\\u0000\\\\"\ntask = "path"\n'
                 'user = "perfect"\nk_d = 0.5\n')
    # in this process (tests/_programs.py; the hostile files above run the
    # program in new interpreters)
    r = run_program("check_margins.py", str(p))
    assert r.returncode == 1, r.stderr
    lines = r.stdout.splitlines()
    assert not any(ln.startswith("ok: PASS") for ln in lines)
    assert "\x00" not in r.stdout
    assert lines[1].startswith("x\\nok: PASS\\x00\\\\  ")  # escaped, one line
    assert lines[2].startswith("x\\nok: PASS\\x00\\\\: FAIL: unstable")
    assert lines[-1] == "0 of 1 designs pass"


def test_display_name_escapes_separators_and_keeps_printable_text():
    assert gate.display_name("a\u2028b\tc") == "a\\u2028b\\tc"
    assert gate.display_name("path, coopératif") == "path, coopératif"


def test_internal_error_exits_3_not_1(tmp_path, capsys, monkeypatch):
    mod = program("check_margins.py")
    p = tmp_path / "d.toml"
    p.write_text(_DESIGN.format(name="x", extra=""))

    def broken(design):
        raise RuntimeError("boom")

    monkeypatch.setattr(mod, "check_design", broken)
    assert mod.main([str(p)]) == gate.EXIT_INTERNAL == 3
    err = capsys.readouterr().err
    assert "internal error: RuntimeError: boom" in err


def test_library_value_error_of_a_design_exits_2(tmp_path, monkeypatch):
    mod = program("check_margins.py")
    p = tmp_path / "d.toml"
    p.write_text(_DESIGN.format(name="x", extra=""))

    def refuses(design):
        raise ValueError("k_d=0.5 is refused")

    monkeypatch.setattr(mod, "check_design", refuses)
    with pytest.raises(SystemExit) as exc:
        mod.main([str(p)])
    assert exc.value.code == gate.EXIT_INVALID == 2


def test_exit_codes_are_documented():
    r = subprocess.run([sys.executable, SCRIPT, "--help"], capture_output=True,
                       text=True, env=dict(os.environ, PYTHONPATH=os.path.abspath(ROOT)),
                       timeout=60)
    assert r.returncode == 0
    for code in ("0", "1", "2", "3", "130"):
        assert any(ln.strip().startswith(code + " ") for ln in r.stdout.splitlines()), code
    assert "EXIT_INTERNAL" in gate.__doc__ and "MAX_DESIGNS" in gate.__doc__
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        readme = fh.read()
    assert "3 for an internal error" in readme
