"""Where the paper-figure programs write by default, and reproduce_paper.py
--json (issue 10: validate.py, reproduce_paper.py and explain_paper.py wrote
into the tracked paper_figs/ by default).

References: the repository's tracked files (``git ls-files``), the paper's
Tables I-II as printed (section V), and the CSV files of the same run.
"""

import csv
import json
import os
import subprocess

import pytest

from _programs import program

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class _Stop(Exception):
    pass


@pytest.mark.parametrize("name, argv", [
    ("validate", []), ("reproduce_paper", []), ("explain_paper", []),
])
def test_default_output_is_outside_the_tracked_tree(name, argv, monkeypatch, tmp_path):
    mod = program(f"{name}.py")
    seen = {}

    def stop(parser, cls, out, *a, **kw):  # the folder check runs before any work
        seen["out"] = out
        raise _Stop

    monkeypatch.setattr(mod, "out_or_exit", stop)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(_Stop):
        mod.main(argv + ["--no-progress"])
    assert os.path.normpath(seen["out"]) == os.path.join("out", "paper_figs")
    # out/ is ignored by git; paper_figs/ is tracked
    ignored = subprocess.run(["git", "check-ignore", "-q", "out/paper_figs/validation.csv"],
                             cwd=ROOT)
    assert ignored.returncode == 0
    tracked = subprocess.run(["git", "ls-files", "paper_figs"], cwd=ROOT,
                             capture_output=True, text=True).stdout.split()
    assert "paper_figs/validation.csv" in tracked
    # --out paper_figs still selects the tracked copy
    monkeypatch.chdir(ROOT)
    with pytest.raises(_Stop):
        mod.main(argv + ["--out", "paper_figs", "--no-progress"])
    assert seen["out"] == "paper_figs"


#: The paper's Tables I and II (section V) as printed; Table II's first row
#: reads "59 069 / 4 320" in the text, 59.069 / 4.320 px.
PAPER = {"table1": [(0.0, 12.771, 0.344, 1508.7, 211.977),
                    (0.3, 12.221, 0.106, 288.090, 66.945),
                    (0.6, 14.091, 0.809, 288.840, 43.267)],
         "table2": [(0.0, 12.023, 0.069, 59.069, 4.320),
                    (0.3, 12.025, 0.069, 89.774, 13.668),
                    (0.6, 13.035, 1.124, 176.550, 29.669)]}


@pytest.mark.slow
def test_reproduce_paper_json(tmp_path, capsys):
    """--json (issue 10: reproduce_paper.py had none): one object whose
    tables are the CSV files' and the paper's."""
    mod = program("reproduce_paper.py")
    out = tmp_path / "figs"
    assert mod.main(["--out", str(out), "--json", "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert text.count("\n") == 1
    obj = json.loads(text)
    assert obj["out"] == str(out) and obj["seconds"] > 0
    written = set(os.listdir(out)) - {"reproduce_paper.manifest.json"}
    assert set(obj["files"]) == written
    for name in ("table1", "table2"):
        rows = list(csv.DictReader(open(out / f"{name}.csv")))
        assert len(obj["tables"][name]) == len(rows) == 3
        for ours, row, paper in zip(obj["tables"][name], rows, PAPER[name]):
            assert ours["c_tau"] == float(row["c_tau"])
            assert round(ours["time_mean_s"], 3) == float(row["time_mean_s"])
            assert round(ours["error_mean_px"], 1) == float(row["error_mean_px"])
            assert tuple(ours["paper"].values()) == paper
