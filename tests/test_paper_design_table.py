"""paper_figs/README.md's design table against the run it reports.

The table of the section "controller elements over an operator box" states
certified numbers of ``python scripts/recommend.py ... --out paper_figs/design``
(the committed ``paper_figs/design/recommend_{path,rcm}_human.json``).  A
certified number rounded to nearest can claim more than is proved (a lower
end rounded up, a stable set's end moved out), so each one is checked to be
rounded the safe way for what it claims, and to be the JSON's value to the
digits it shows: a lower end or a gain margin at or below the JSON's, an
upper end at or above it, a stable set's or feasible range's end inside.
"""

import json
import os
import re

import pytest
from _programs import ROOT

_ELEMENT = {"force filter": "force_filter_hz", "virtual mass": "virtual_mass",
            "velocity loop": "velocity_bandwidth_hz"}


def _rows():
    with open(os.path.join(ROOT, "paper_figs", "README.md"), encoding="utf-8") as fh:
        text = fh.read()
    head = text.index("| task (forces) | element, range scanned |")
    rows = []
    for line in text[head:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _design(task, element):
    name = {"path": "path", "cone": "rcm"}[task]
    with open(os.path.join(ROOT, "paper_figs", "design", f"recommend_{name}_human.json"),
              encoding="utf-8") as fh:
        data = json.load(fh)
    (d,) = [d for d in data["designs"] if d["variable"] == _ELEMENT[element]]
    return d


def _close(stated, exact, digits):
    # the stated number is the exact one to the digits it shows (one unit of
    # its last digit, the safe rounding's step)
    return abs(stated - exact) <= 10.0 ** -digits * (1 + 1e-9)


def _decimals(s):
    return len(s.split(".")[1]) if "." in s else 0


ROWS = _rows()


def test_the_table_has_its_six_rows():
    assert [(r[0].split()[0], r[1].split(",")[0]) for r in ROWS] == [
        ("path", "force filter"), ("path", "virtual mass"), ("path", "velocity loop"),
        ("cone", "force filter"), ("cone", "virtual mass"), ("cone", "velocity loop")]


@pytest.mark.parametrize("row", ROWS, ids=[f"{r[0].split()[0]}-{r[1].split(',')[0]}"
                                          for r in ROWS])
def test_certified_numbers_are_rounded_the_safe_way(row):
    task, element = row[0].split()[0], row[1].split(",")[0]
    d = _design(task, element)
    de = d["design"]
    # the k_d sets: (0, x), certified, x at or below the set's end
    for cell, exact in ((row[4], d["stable_kd"][0][1]), (row[5], d["design_kd_pieces"][0][1])):
        m = re.fullmatch(r"\(0, ([0-9.]+)\), certified", cell)
        assert m, cell
        assert float(m.group(1)) <= exact and _close(float(m.group(1)), exact,
                                                    _decimals(m.group(1))), (cell, exact)
    # the gain margin: at or below
    m = re.match(r"([0-9.]+) \(", row[6])
    assert m and row[6].endswith("certified"), row[6]
    gm = de["gain_margin"]
    assert float(m.group(1)) <= gm and _close(float(m.group(1)), gm, _decimals(m.group(1))), \
        (row[6], gm)
    # the phase and delay margin brackets: the lower end at or below the proved
    # one, the upper end at or above the real operator's margin
    w = de["worst_operator"]
    for cell, key, scale in ((row[7], "phase_margin_deg", 1.0), (row[8], "delay_margin_s", 1e3)):
        if cell.startswith("none"):
            assert key not in w or w[key].get("lower_bound") is None, (cell, w.get(key))
            continue
        m = re.match(r"\[([0-9.]+), ([0-9.]+)\] (deg|ms)", cell)
        assert m and cell.endswith("certified"), cell
        lo, hi = w[key]["lower_bound"] * scale, w[key]["value"] * scale
        assert float(m.group(1)) <= lo and _close(float(m.group(1)), lo, _decimals(m.group(1)))
        assert float(m.group(2)) >= hi and _close(float(m.group(2)), hi, _decimals(m.group(2)))
    # the feasible range: its ends inside the located boundaries
    setting = row[2].split(" (")[0]
    bounds = d["boundaries"]
    m = re.fullmatch(r"([0-9.]+) Hz <= f_\w <= ([0-9.]+) Hz", setting)
    if m:
        assert float(m.group(1)) >= bounds[0] and float(m.group(2)) <= bounds[1], (setting, bounds)
        return
    m = re.fullmatch(r"f_\w <= ([0-9.]+) Hz", setting)
    if m:
        assert float(m.group(1)) <= bounds[-1], (setting, bounds)
        return
    m = re.fullmatch(r"m_v >= ([0-9.]+) kg( m\^2)?", setting)
    assert m, setting
    assert float(m.group(1)) >= bounds[0], (setting, bounds)
