"""README.md against the package: its examples run and say what they print,
its layout lists the folders, its licence is the package's.

References: the fixture law's closed form (eq. 11 and the admittance
``v = c([D_g] + c_tau <D_g>) f`` with ``[D_g]`` the projection onto
``D_g``), written out with numpy here; the files themselves.
"""

import os
import re
import sys

import numpy as np
import pytest
from _programs import run_program

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir)


def _readme():
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as fh:
        return fh.read()


def _section(title):
    text = _readme()
    start = text.index(title)
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


def test_fixture_law_example_prints_the_closed_form(capsys):
    """Regression (issue 10): the example used k_d = 0.5 with the path's
    numbers, a gain unstable on the path."""
    block = re.search(r"```python\n(.*?)```", _section("## The fixture law in five lines"),
                      re.S).group(1)
    assert len(block.strip().splitlines()) == 5
    exec(compile(block, "README.md", "exec"), {})
    printed = np.array([float(v) for v in re.findall(r"[-+0-9.e]+",
                                                      capsys.readouterr().out)])
    # closed form: D_g = (1 - k_d) [D] f + k_d |f| <D> u, then the projection
    f, u, c, c_tau, k_d = np.array([2.0, 0.0]), np.array([0.0, -2.236]), 0.004, 0.3, 0.055
    Dg = (1 - k_d) * f + k_d * np.linalg.norm(f) * u
    P = np.outer(Dg, Dg) / Dg.dot(Dg)
    v = c * (P + c_tau * (np.eye(2) - P)) @ f
    assert printed == pytest.approx(v, abs=5e-9)  # numpy prints 8 decimals
    # the comment's numbers: 7.9 mm/s along, 0.72 mm/s back
    assert round(v[0] * 1e3, 1) == 7.9 and round(-v[1] * 1e3, 2) == 0.72
    # and the gains are the autonomous path's defaults
    from models.params import paper_design

    p = paper_design("path", "perfect")
    assert (p["c"], p["c_tau"], p["k_d"]) == (c, c_tau, k_d)
    assert 0.1e-3 * p["error_scale"] == pytest.approx(2.236, abs=1e-3)


def test_layout_lists_every_top_level_folder():
    import subprocess

    rows = re.findall(r"^\| `([^`]+)/` \|", _section("## Layout"), re.M)
    assert {"bench", "designs", ".ci"} <= set(rows)
    try:  # the tracked folders (untracked ones such as out/ or .venv/ aside)
        files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True,
                               text=True, check=True, timeout=60).stdout.split()
    except (OSError, subprocess.SubprocessError):
        pytest.skip("not a git checkout")
    tracked = {f.split("/", 1)[0] for f in files if "/" in f}
    assert set(rows) == tracked


def test_set_up_says_virtual_environment_and_keeps_two_commands():
    setup = _section("## Set-up on a fresh machine")
    assert "python3 -m venv" in setup and setup.index("venv") < setup.index("main-command")
    for marker in ("main-command", "test-command"):
        block = re.search(rf"<!-- {marker} -->\n```\n(.*?)```", setup, re.S).group(1)
        assert len(block.strip().splitlines()) == 1


def test_licence_file_matches_pyproject():
    if sys.version_info >= (3, 11):
        import tomllib
    else:
        tomllib = pytest.importorskip("tomli")
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as fh:
        meta = tomllib.load(fh)
    # SPDX string form (PEP 639); setuptools reads it from version 77.0
    assert meta["project"]["license"] == "BSD-3-Clause"
    assert meta["project"]["license-files"] == ["LICENSE"]
    req = [r for r in meta["build-system"]["requires"] if r.startswith("setuptools")]
    version = tuple(int(x) for x in re.search(r">=([0-9.]+)", req[0]).group(1).split("."))
    assert version >= (77, 0)
    with open(os.path.join(ROOT, "LICENSE"), encoding="utf-8") as fh:
        text = fh.read()
    assert text.startswith("BSD 3-Clause License")
    # the three clauses of the SPDX BSD-3-Clause text
    assert "Neither the name of the copyright holder nor the names of its" in text


def test_gain_map_row_lists_every_axis():
    from analysis.gainmap import AXES

    row = [ln for ln in _readme().splitlines() if ln.startswith("| `python scripts/gain_map.py`")]
    assert len(row) == 1
    named = re.findall(r"`([a-z_]+)`", row[0].split("NAME one of", 1)[1])
    assert set(named) == set(AXES)


def test_your_own_loop_example_prints_the_closed_form(capsys):
    """The README's user-loop example: z - 1 + 0.5 k is stable iff
    |1 - 0.5 k| < 1, i.e. 0 < k < 4, so the gain margin is 4 (through z = -1,
    which python-control 0.10.2 misses: it reports inf, flagged)."""
    block = re.search(r"```python\n(.*?)```", _section("## Your own loop"), re.S).group(1)
    exec(compile(block, "README.md", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    lo, hi = (float(x) for x in re.findall(r"[-+0-9.e]+", lines[0]))
    assert lo == 0.0 and hi == pytest.approx(4.0, abs=1e-12)
    gm, cgm, agrees = lines[1].split()
    assert float(gm) == pytest.approx(4.0, abs=1e-12)
    assert cgm == "inf" and agrees == "False"


def test_own_fixture_example_runs_and_prints(capsys):
    """The 'Your own fixture' example runs and prints what the text says;
    its boundary is analysis.stable_kd_intervals('path') of the straight
    line (the per-task polynomial route), to the 6 digits printed."""
    sec = _section("## Your own fixture")
    block = re.search(r"```python\n(.*?)```", sec, re.S).group(1)
    exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out
    for line in out.strip().splitlines():
        assert f"`{line}`" in sec
    from analysis import stable_kd_intervals

    ref = stable_kd_intervals("path", "perfect", c=0.004, c_tau=0.3, force=2.0,
                              servo_period=1 / 300, servo_delay=1 / 300,
                              sensor_period=1 / 30, sensor_latency=1 / 30,
                              error_scale=22360.68)
    assert f"to {ref.intervals[0][1]:.6f}" in out
    # the gain margin of a loop g L_1 at k_d: g*/g, with g* from the line's set
    g_star = ref.intervals[0][1] / (1 - ref.intervals[0][1])
    assert f"k_d = 0.055: {g_star / (0.055 / 0.945):.4f}" in out


def _block(sec, marker):
    return re.search(rf"<!-- {marker} -->\n```[a-z]*\n(.*?)```", sec, re.S).group(1)


@pytest.mark.slow
def test_own_fixture_command_lines_and_gate(tmp_path):
    """The section's user module, commands and design file, run from a
    folder of the user's own: each command's first line is the one the text
    quotes; the gate passes both designs and exits 0.  The first command
    runs in a new interpreter (the user's module found from the working
    folder of a new process); the others run their program's main(argv) in
    this process from the same folder (tests/_programs.py; each program has
    a subprocess test in its own test file)."""
    import subprocess

    sec = _section("## Your own fixture")
    (tmp_path / "my_fixture.py").write_text(_block(sec, "my-fixture"))
    (tmp_path / "my_designs.toml").write_text(_block(sec, "my-designs"))
    env = dict(os.environ, PYTHONPATH=os.path.abspath(ROOT), MPLBACKEND="Agg",
               VFSTAB=os.path.abspath(ROOT))
    commands = [c for c in _block(sec, "fixture-commands").splitlines() if c.strip()]
    assert len(commands) == 5
    for i, cmd in enumerate(commands):
        words = cmd.split()
        assert words[0] == "python" and words[1].startswith("$VFSTAB/scripts/"), cmd
        if i == 0:
            argv = [sys.executable] + cmd.replace("$VFSTAB", env["VFSTAB"]).split()[1:]
            r = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path,
                               env=env, timeout=600)
        else:
            r = run_program(words[1][len("$VFSTAB/scripts/"):], *words[2:], cwd=tmp_path)
        assert r.returncode == 0, (cmd, r.stderr)
        lines = r.stdout.strip().splitlines()
        flat = " ".join(sec.split())
        if "check_margins" in cmd:
            assert lines[-1] == "2 of 2 designs pass" and f"`{lines[-1]}`" in sec
        elif "--validate" in cmd:  # both lines: the set and the simulator's verdict
            assert all(f"`{line}`" in flat for line in lines), lines
            assert lines[-1].endswith("agrees with the linear boundary")
        else:
            assert f"`{lines[0]}`" in " ".join(sec.split()), (cmd, lines[0])
