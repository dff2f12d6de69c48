"""Certified and boundary numbers of the READMEs against what backs them.

Every number checked here states a proved quantity or an exact boundary (a
stable set's end, a stability boundary of the linear model, a margin, a
feasible range's end, a bracket).  A number rounded to nearest can claim
more than is proved (a set's end moved out, a margin up), so each one is
checked to be rounded the safe way for what it claims and to be its
source's value to the digits it shows (within one unit of its last digit):

* ``"down"``: at or below the exact value (a stable set's upper end, "stable
  up to X", a boundary stated without a side, a margin, a bracket's lower
  end);
* ``"up"``: at or above it (a stable piece's lower end, a feasible range's
  lower end, a bracket's upper end, a radius offered as evidence of
  stability).

The sources are committed files (``paper_figs/validation*.csv``, the
``kd_linear`` column; ``paper_figs/design/*.json``, the ``recommend.py``
run of the design section; tests/test_paper_design_table.py checks that
section's table) and closed forms computed here with the math module
(300/301; the autonomous cone's force pieces, stable iff
``0 < sin 2a - sin a < 1``, ``a = c F T``: tests/test_stability_soundness.py
checks the code against the same closed form).  No program runs here.
Numbers whose only source is a program run (``explain_paper.py``,
``margins.py``) are listed in the audit's report, not here.

Besides the rows, every number of paper_figs/README.md with at least five
decimals within one unit of its last digit of one of the paper designs'
``k_d*`` must be at or below it (a 6-digit ``k_d*`` anywhere in the text).
"""

import csv
import functools
import json
import math
import os
import re

import pytest
from _programs import ROOT


def _text(name):
    with open(os.path.join(ROOT, name), encoding="utf-8") as fh:
        return " ".join(fh.read().split())  # line breaks inside a sentence


@functools.lru_cache(maxsize=None)
def _csv(name):
    with open(os.path.join(ROOT, "paper_figs", name), encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def _kd_linear(name, **match):
    rows = [r for r in _csv(name) if all(r[k] == v for k, v in match.items())]
    assert len(rows) == 1, (name, match, len(rows))
    return float(rows[0]["kd_linear"])


@functools.lru_cache(maxsize=None)
def _design(task, variable):
    name = {"path": "path", "cone": "rcm"}[task]
    with open(os.path.join(ROOT, "paper_figs", "design", f"recommend_{name}_human.json"),
              encoding="utf-8") as fh:
        (d,) = [d for d in json.load(fh)["designs"] if d["variable"] == variable]
    return d


def _bisect(f, lo, hi):
    # a sign change of f in [lo, hi] to the last bit (the reference of the
    # closed-form rows, independent of the package's scans)
    flo = f(lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if (f(mid) > 0) == (flo > 0):
            lo, flo = mid, f(mid)
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _cone_force(k):
    """The autonomous cone's stable force pieces at k_d = 0.5 (c = 5 rad/(N m s),
    T = 1/300 s): 0 < x(a) < 1, x = sin 2a - sin a, a = c F T, F = 60 a N m.
    Ends: x = 0 at a = pi/3, pi, 5 pi/3; x = 1 at a = 3 pi/2 and at the root
    of x = 1 in (pi, 3 pi/2)."""
    x = lambda a: math.sin(2 * a) - math.sin(a) - 1.0  # noqa: E731
    ends = [math.pi / 3, math.pi, _bisect(x, math.pi + 0.1, 1.2 * math.pi),
            1.5 * math.pi, 5 * math.pi / 3]
    return 60.0 * ends[k]


# the sources: name -> exact value
S = {
    # validation CSVs, kd_linear (the exact linear boundary of each case)
    "path/perfect": lambda: _kd_linear("validation_full.csv", task="path", user="perfect",
                                       label="c_tau=0.3, force=2, sensor_latency=0.0333333, "
                                             "servo_delay=0.00333333"),
    "path/human": lambda: _kd_linear("validation_extras.csv", variant="documented operator",
                                     task="path"),
    "rcm/human": lambda: _kd_linear("validation_extras.csv", variant="documented operator",
                                    task="rcm"),
    "path/human arm": lambda: _kd_linear("validation_extras.csv", task="path",
                                         variant="van Beek arm only (sees the display)"),
    "rcm/perfect": lambda: _kd_linear("validation.csv", task="rcm", user="perfect",
                                      label="c_tau=0, error_scale=1, force=0.2, "
                                            "servo_delay=0.00333333"),
    "cone grid min": lambda: min(float(r["kd_linear"]) for r in _csv("validation.csv")
                                 if r["task"] == "rcm" and r["kd_linear"]),
    "sine 0.6 4N 1fr 0": lambda: _kd_linear(
        "validation_full.csv", task="path", user="perfect",
        label="c_tau=0.6, force=4, sensor_latency=0.0333333, servo_delay=0"),
    "sine 0.6 4N 2fr 0": lambda: _kd_linear(
        "validation_full.csv", task="path", user="perfect",
        label="c_tau=0.6, force=4, sensor_latency=0.0666667, servo_delay=0"),
    "sine 0.6 4N 2fr 1": lambda: _kd_linear(
        "validation_full.csv", task="path", user="perfect",
        label="c_tau=0.6, force=4, sensor_latency=0.0666667, servo_delay=0.00333333"),
    "sine 0.6 2N 2fr 1": lambda: _kd_linear(
        "validation_full.csv", task="path", user="perfect",
        label="c_tau=0.6, force=2, sensor_latency=0.0666667, servo_delay=0.00333333"),
    # the design section's recommend.py run (paper_figs/design/*.json)
    "path velocity lo": lambda: _design("path", "velocity_bandwidth_hz")["boundaries"][0],
    "path velocity hi": lambda: _design("path", "velocity_bandwidth_hz")["boundaries"][1],
    "path velocity rho": lambda: _design("path", "velocity_bandwidth_hz")["design"]["spectral_radius"],
    "cone velocity rho": lambda: _design("cone", "velocity_bandwidth_hz")["design"]["spectral_radius"],
    "cone mass kg at 0.1 m": lambda: _design("cone", "virtual_mass")["boundaries"][0] / 0.1 ** 2,
    "path filter gm": lambda: _design("path", "force_filter_hz")["design"]["gain_margin"],
    "path filter pm lo": lambda: _design("path", "force_filter_hz")["design"]["worst_operator"][
        "phase_margin_deg"]["lower_bound"],
    "path filter pm hi": lambda: _design("path", "force_filter_hz")["design"]["worst_operator"][
        "phase_margin_deg"]["value"],
    "path filter dm lo ms": lambda: 1e3 * _design("path", "force_filter_hz")["design"][
        "worst_operator"]["delay_margin_s"]["lower_bound"],
    "path filter dm hi ms": lambda: 1e3 * _design("path", "force_filter_hz")["design"][
        "worst_operator"]["delay_margin_s"]["value"],
    # closed forms
    "300/301": lambda: 300 / 301,
    **{f"cone force {k}": (lambda k=k: _cone_force(k)) for k in range(5)},
}

P, R = "paper_figs/README.md", "README.md"

#: (file, pattern with one group per number, [(source, direction) per group])
ROWS = [
    # the stability section: the paper designs' boundaries
    (P, r"stable up to ([0-9.]+) in the linear model", [("rcm/human", "down")]),
    (P, r"The cone's default boundary is ([0-9.]+),", [("rcm/perfect", "down")]),
    (P, r"its boundaries then range down to `k_d` = ([0-9.]+)\.", [("cone grid min", "down")]),
    (P, r"\| operator variant \| path, `k_d\*` = ([0-9.]+) \| cone, `k_d\*` = ([0-9.]+) \|",
     [("path/human", "down"), ("rcm/human", "down")]),
    (P, r"\(`k_d\*` = ([0-9.]+) on the path\)", [("path/human arm", "down")]),
    (P, r"the arm moves the boundary from ([0-9.]+) to ([0-9.]+)\.",
     [("path/human", "down"), ("path/human arm", "down")]),
    (P, r"\| path/perfect \| 0\.120 \| ([0-9.]+) \|", [("path/perfect", "down")]),
    (P, r"\| path/human \(canonical operator: pushes along the true tangent\) \| 0\.120 \| "
        r"([0-9.]+) \|", [("path/human", "down")]),
    (P, r"\| rcm/perfect \| ([0-9.]+) \| 0\.5000 \+0\.8660j \|", [("rcm/perfect", "down")]),
    (P, r"\| rcm/human \| ([0-9.]+) \| 0\.5000 \+0\.8660j \|", [("rcm/human", "down")]),
    (P, r"\| path/perfect \| ([0-9.]+) \| 0\.5495 ", [("path/perfect", "down")]),
    (P, r"\| path/human \| ([0-9.]+) \| 0\.5502 ", [("path/human", "down")]),
    (P, r"the linear limits are ([0-9.]+) \(cone, autonomous\) and ([0-9.]+) \(path, cooperative\)",
     [("rcm/perfect", "down"), ("path/human", "down")]),
    (P, r"both modes are stable up to ([0-9.]+) and ([0-9.]+) \(",
     [("rcm/perfect", "down"), ("rcm/human", "down")]),
    (P, r"stable up to `k_d` = ([0-9.]+)-([0-9.]+)\.", [("rcm/perfect", "down"), ("rcm/human", "down")]),
    (P, r"\(`k_d` may go to ([0-9.]+)\)", [("rcm/perfect", "down")]),
    (P, r"\| px \(22360\.68 /m\) \| ([0-9.]+) \|", [("path/human", "down")]),
    (P, r"crossing T a = 1 at k_d = 300/301 = ([0-9.]+),", [("300/301", "down")]),
    # the full simulator: the straight path's boundary of the sine cases
    (P, r"above the straight path's boundary \(([0-9.]+), ([0-9.]+)\)",
     [("sine 0.6 4N 2fr 0", "down"), ("sine 0.6 4N 2fr 1", "down")]),
    (P, r"\(perfect user, six cases: ([0-9.]+) straight, stable to [0-9.]+, one frame, no servo "
        r"delay; ([0-9.]+) straight,", [("sine 0.6 4N 1fr 0", "down"), ("sine 0.6 4N 2fr 0", "down")]),
    (P, r"\(0\.11477 against ([0-9.]+)\)", [("sine 0.6 4N 2fr 0", "down")]),
    (P, r"orbit 0\.20649 against the straight ([0-9.]+):", [("sine 0.6 2N 2fr 1", "down")]),
    # the autonomous cone's stable force pieces (certified Rouche scan): ends inward
    (P, r"\| rcm/perfect \| 0\.5 \| 0\.2 N m \| \(0, ([0-9.]+)\), \(([0-9.]+), ([0-9.]+)\), "
        r"\(([0-9.]+), ([0-9.]+)\) N m, repeating",
     [("cone force 0", "down"), ("cone force 1", "up"), ("cone force 2", "down"),
      ("cone force 3", "up"), ("cone force 4", "down")]),
    (P, r"no torque below ([0-9.]+) N m destabilises", [("cone force 0", "down")]),
    # the design section's prose (the recommend.py run)
    (P, r"on the path the loop is feasible between ([0-9.]+) and ([0-9.]+) Hz \(below ([0-9.]+) Hz",
     [("path velocity lo", "up"), ("path velocity hi", "down"), ("path velocity lo", "down")]),
    (P, r"every vertex is stable at 0\.08 \(largest radius ([0-9.]+) and ([0-9.]+)\)",
     [("path velocity rho", "up"), ("cone velocity rho", "up")]),
    (P, r"m_v >= [0-9.]+ kg m\^2 \(([0-9.]+) kg at the 0\.1 m lever\)",
     [("cone mass kg at 0.1 m", "up")]),
    (P, r"--force-filter-hz 50\.3728` and the box: gain margin ([0-9.]+) \(certified\), phase "
        r"margin in \[([0-9.]+), ([0-9.]+)\] deg and delay margin in \[([0-9.]+), ([0-9.]+)\] ms",
     [("path filter gm", "down"), ("path filter pm lo", "down"), ("path filter pm hi", "up"),
      ("path filter dm lo ms", "down"), ("path filter dm hi ms", "up")]),
    # README.md
    (R, r"the stable set is `0 < k_d < ([0-9.]+)`", [("path/perfect", "down")]),
    (R, r"gives as ([0-9.]+)\)", [("path/perfect", "down")]),
]


def _decimals(s):
    return len(s.split(".")[1]) if "." in s else 0


def _safe(stated, exact, direction):
    """'' when the stated number is safe and its source's to its digits, else why."""
    x = float(stated)
    unit = 10.0 ** -_decimals(stated) * (1 + 1e-9)
    if direction == "down" and not x <= exact:
        return f"{stated} is above {exact!r} (must be at or below)"
    if direction == "up" and not x >= exact:
        return f"{stated} is below {exact!r} (must be at or above)"
    if abs(x - exact) > unit:
        return f"{stated} is not {exact!r} to its digits"
    return ""


def _check(name, pattern, groups):
    found = re.findall(pattern, _text(name))
    assert found, f"{name}: no match for {pattern!r} (the sentence changed?)"
    bad = []
    for m in found:
        m = (m,) if isinstance(m, str) else m
        assert len(m) == len(groups), (pattern, m)
        for stated, (src, direction) in zip(m, groups):
            why = _safe(stated, S[src](), direction)
            if why:
                bad.append(f"{src}: {why}")
    return bad


@pytest.mark.parametrize("row", ROWS, ids=[f"{r[0].split('/')[0]}:{r[2][0][0]}:{i}"
                                          for i, r in enumerate(ROWS)])
def test_stated_number_is_safe_and_its_sources(row):
    name, pattern, groups = row
    assert _check(name, pattern, groups) == []


def test_every_six_digit_kd_star_of_the_paper_designs_is_rounded_down():
    # any number with >= 5 decimals within one unit of its last digit of a
    # paper design's k_d* is that k_d*, and must not be above it
    text = _text(P)
    bad = []
    for src in ("path/perfect", "path/human", "rcm/perfect", "rcm/human", "path/human arm"):
        exact = S[src]()
        for s in re.findall(r"(?<![0-9.])0\.[0-9]{5,}", text):
            if abs(float(s) - exact) <= 10.0 ** -_decimals(s) and float(s) > exact:
                bad.append((src, s, exact))
    assert bad == []


def test_the_checks_fail_on_unsafe_roundings():
    # the test's own mutants: each number rounded to nearest where that is
    # the unsafe side, or off by more than its digits
    assert _safe("0.193404", S["path/human"](), "down")        # 0.19340399...
    assert _safe("0.193402", S["path/human"](), "down")        # two units below
    assert _safe("282.7", S["cone force 3"](), "up")           # 282.743...
    assert _safe("314.2", S["cone force 4"](), "down")         # 314.159...
    assert not _safe("0.193403", S["path/human"](), "down")
    assert not _safe("282.8", S["cone force 3"](), "up")
    mutated = _text(P).replace("boundary from 0.193403 to", "boundary from 0.193404 to")
    pattern = r"the arm moves the boundary from ([0-9.]+) to ([0-9.]+)\."
    (m,) = re.findall(pattern, mutated)
    assert _safe(m[0], S["path/human"](), "down")


def test_the_figures_label_the_kd_stars_rounded_down():
    """paper_figs/analysis_kd_factors.png's notes (and analysis_kd_runs.png's
    title, the same helper) state stable limits k_d*: rounded down to their
    four digits.  To nearest (``.4g``, before) the cone's 0.9966777 read
    0.9967, the timing group's 0.7057666 0.7058, c's 0.000191786 0.0001918."""
    from types import SimpleNamespace

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.validate import plot_kd_gap
    from analysis.validate.plot import format_down

    def step(name, kd):
        return SimpleNamespace(name=name, kd_star=kd, log_ratio=1.0)

    # the k_d* of explain_kd_gap(("path", "human"), ("rcm", "perfect")) on the
    # defaults (explain_paper.py --json; the paper design's ends also in
    # paper_figs/validation_extras.csv)
    expl = SimpleNamespace(
        grouped=[step("timing", 0.7057665689093834)],
        one_at_a_time=[step("c", 0.00019178562355416675)],
        chain=[step("1 - c_tau", 0.9966777408637874)],
        base_step=step("base", S["path/human"]()), total_log_ratio=7.13,
        base=("path", "human"), target=("rcm", "perfect"))
    fig, axes = plt.subplots(1, 2)
    try:
        texts = {a.get_text() for a in plot_kd_gap(expl, axes) if hasattr(a, "get_text")}
    finally:
        plt.close(fig)
    assert {"k_d* = 0.7057", "k_d* = 0.0001917", "0.9966", "0.1934"} <= texts, texts
    for x in (0.9966777837869283, 0.19174263269895883, 29.705854077835443, 1.0, 5361.599):
        s = format_down(x)
        assert float(s) <= x and x - float(s) <= 10 ** (math.floor(math.log10(x)) - 3), (x, s)


def test_printed_stable_sets_round_their_ends_inward():
    """README.md quotes these printouts: StableSet.describe() (10 digits),
    stable_kd.py (9 decimals) and fixture_kd.py (6 digits) printed a piece's
    upper end to nearest, above the proved end (the straight path's
    0.19174263269895883 as 0.1917426327, 0.191742633 and 0.191743; the
    README's box set 0.6221972045907 as 0.6221972046).  The lower end 0
    prints as 0 either way.  Reference: the exact
    end of stable_kd_intervals, its digits cut by string slicing here."""
    from _programs import run_program

    from analysis import stable_kd_intervals

    s = stable_kd_intervals("path", "perfect")
    (lo, hi), = s.intervals
    assert lo == 0.0 and repr(hi).startswith("0.19174263269")  # the end, to 12 digits
    assert s.describe().startswith("(0, 0.1917426326)"), s.describe()
    r = run_program("stable_kd.py", "--task", "path", "--user", "perfect")
    assert r.returncode == 0 and "stable k_d pieces (0.000000000, 0.191742632)" in r.stdout, \
        r.stdout
    # fixture_kd.py's line ([0, 0.191742), was 0.191743): tests/test_readme.py's
    # fixture commands (slow) compare it with README.md's quote


def test_root_locus_labels_its_crossings_on_the_stable_side():
    """paper_figs/analysis_root_locus.png labels the crossings k_d* of the
    cone and the path (.6g to nearest before: 0.996678 and 0.193404, above
    the ends 0.99667778 and 0.19340399 of validation.csv /
    validation_extras.csv).  A locus stable below its crossing (an upper
    end) is labelled rounded down, one stable above it (a lower end) up:
    two loci of four grid points each, the cone's pole pair z^2 - z + x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from analysis import plot_root_locus
    from analysis.rootlocus import RootLocus

    end = S["rcm/perfect"]()
    labels = []
    for stable in ([True, True, False, False], [False, False, True, True]):
        k = np.array([0.5, 0.996, end, 0.998])
        x = np.array([0.0033, 0.8, 1.0, 1.2])
        poles = np.array([np.roots([1.0, -1.0, v]) for v in x])
        rl = RootLocus(k_d=k, gains=k / (1 - k), poles=poles, stable=np.array(stable),
                       crossings=((end, complex(0.5, 0.8660254037844386)),), dt=1 / 300,
                       method="eigvals", control_max_error=0.0,
                       design=dict(task="rcm", user="perfect"))
        fig, ax = plt.subplots()
        try:
            texts = [t.get_text() for t in plot_root_locus(rl, ax=ax, labels=())["labels"]]
        finally:
            plt.close(fig)
        labels += [t for t in texts if t.startswith("k_d=")]
    assert labels == ["k_d=0.996677", "k_d=0.996678"], labels
    assert not _safe(labels[0][4:], end, "down") and not _safe(labels[1][4:], end, "up")


def test_margins_printouts_round_margins_down_and_brackets_outward():
    """margins.py printed margins, a k_d piece and the certified brackets to
    nearest (the paper's path design: phase margin 55.3779 as 55.38, k_d* as
    0.193404; README's tick-rate box: PM in [61.63186, 61.69355] as
    [61.6319, 61.6936], DM in [0.02049772, 0.020518236] as [0.0204977,
    0.0205182]), which is how the READMEs' unsafe roundings began.  Now a
    margin and a bracket's lower end down, an upper end up, a piece inward;
    the references: the exact values of analysis.margins at 12+ digits."""
    from _programs import run_program

    from analysis import margins

    m = margins("path", "human", k_d=0.08, python_control=False)
    assert repr(m.phase_margin_deg).startswith("55.37788") and m.kd_max == S["path/human"]()
    r = run_program("margins.py", "--task", "path", "--user", "human", "--k-d", "0.08")
    assert r.returncode == 0, r.stderr
    assert "k_d piece (0, 0.193403)" in r.stdout and "phase margin     55.37 deg" in r.stdout, \
        r.stdout
    assert "disk margin      0.7714 " in r.stdout, r.stdout  # 0.77146
    tick = dict(sensor_period=1 / 300, sensor_latency=1 / 300)
    b = margins("path", "human", k_d=0.3, arm_mass=(0.5, 1.0), arm_damping=(2.0, 50.0), **tick)
    pm, dm = b.phase_margin_bounds, b.delay_margin_bounds
    assert repr(pm[0]).startswith("61.631859") and repr(pm[1]).startswith("61.693552"), pm
    assert repr(dm[0]).startswith("0.02049771") and repr(dm[1]).startswith("0.02051823"), dm
    assert "phase margin worst over the box in [61.6318, 61.6936] deg" in b.note, b.note
    assert "delay margin worst over the box in [0.0204977, 0.0205183] s" in b.note, b.note


def test_recommend_printout_rounds_sets_inward_and_margins_down():
    """recommend.py's printout (ControllerDesign.describe and its table) of
    the committed design run, from which the design table was read: its k_d
    sets were printed to nearest (the path velocity loop's certified
    0.14937187 as 0.149372 and, in the table at 1 Hz, 0.073049748 as
    0.07305; the cone's 0.98210467 as 0.982105), its gain margin 2.0194213
    as 2.01942 (down by luck)."""
    import dataclasses
    from types import SimpleNamespace

    from analysis.controller_results import ControllerDesign

    def design(task, variable):
        d = dict(_design(task, variable))
        kw = {f.name: d[f.name] for f in dataclasses.fields(ControllerDesign)}
        kw["design"] = SimpleNamespace(**d["design"])
        return ControllerDesign(**kw)

    path, cone = design("path", "velocity_bandwidth_hz"), design("cone", "velocity_bandwidth_hz")
    assert path.stable_kd[0][1] == 0.14937187165129437  # the JSON's
    text = path.describe()
    assert "stable k_d at every grid force: (0, 0.149371)" in text, text
    # the table's gain-margin-2 set at 1 Hz: 0.073049748 (was 0.07305)
    assert "| (0, 0.07304) |" in path.table() and "gain margin      2.01942" in text, text
    assert "stable k_d at every grid force: (0, 0.982104)" in cone.describe()
    assert "k_d meeting gain margin 2: (0, 0.964838)" in cone.describe()  # 0.96483857


def test_explain_paper_prints_boundaries_and_margins_on_the_safe_side():
    """explain_paper.py printed its tables to nearest (the paper designs'
    k_d* 0.193404 / 0.191743 / 0.996678, a* 29.71, the force piece
    (282.7, 314.2)); paper_figs/README.md's stability section copies its
    tables.  Its formatter now rounds a boundary or margin down and a
    piece's lower end up; the values here are the committed CSVs' and the
    closed forms above."""
    from _programs import program

    ep = program("explain_paper.py")
    assert ep._d(S["path/human"](), ".6f") == "0.193403"
    assert ep._d(S["path/perfect"](), ".6f") == "0.191742"
    assert ep._d(S["rcm/perfect"](), ".6f") == "0.996677"
    assert ep._d(29.705854077835443, ".4g") == "29.7"  # a*, explain_kd_gap
    assert ep._f(S["cone force 3"](), ".4g", "up") == "282.8"
    assert ep._f(S["cone force 4"](), ".4g", "down") == "314.1"
    assert ep._f(None, ".4g", "down") == "-" and ep._f(math.inf, ".4g", "down") == "inf"
    text = _text(P)
    for src, row in (("path/human", "| path/human | {} | 0.5502"),
                     ("rcm/perfect", "| rcm/perfect | {} | 0.5000")):
        assert row.format(ep._d(S[src](), ".6f")) in text, row


def test_rounded_ends_across_a_decade_and_of_negative_infinity():
    """format_end's "g" unit is the last shown digit of x itself: where the
    nearest rounding carries into the next decade (0.99996 -> '1'), an upper
    end down was one digit short ('0.999'); format_down, now format_end of
    an upper end, read 9.999e-05 as '9.99e-05' (log10 rounding up to the
    decade).  -inf printed as 'inf'.  Reference: decimal arithmetic on the
    exact value Decimal(x) at x's own last shown digit: the largest such
    decimal whose float is at or below x (an upper end), the smallest at or
    above (a lower end; a short decimal whose float is x itself counts, as
    format_end compares floats)."""
    from decimal import ROUND_CEILING, ROUND_FLOOR, Decimal

    from analysis.stability.results import format_end
    from analysis.validate.plot import format_down

    def exact(x, digits, rounding):
        q = Decimal(1).scaleb(Decimal(x).adjusted() - digits + 1)
        d = Decimal(x).quantize(q, rounding=rounding)
        nxt = d + q if rounding == ROUND_FLOOR else d - q
        ok = float(nxt) <= x if rounding == ROUND_FLOOR else float(nxt) >= x
        return nxt if ok else d

    xs = [0.99996, 0.9999585951995762, 0.09999999999999998, 9.999999999999999e-05,
          9.99996, -0.99996, 999.99996, 0.12344, 0.19174263269895883]
    xs += [math.nextafter(10.0 ** k, 0.0) for k in range(-6, 7)]
    for x in xs:
        for digits in (4, 6, 10):
            hi = format_end(x, f".{digits}g", "hi")
            lo = format_end(x, f".{digits}g", "lo")
            assert Decimal(hi) == exact(x, digits, ROUND_FLOOR), (x, digits, hi)
            assert Decimal(lo) == exact(x, digits, ROUND_CEILING), (x, digits, lo)
        assert Decimal(format_down(x)) == exact(x, 4, ROUND_FLOOR), x
    assert format_end(0.99996, ".4g", "hi") == "0.9999"
    assert format_down(9.999999999999999e-05) == "9.999e-05"
    for side in ("lo", "hi"):
        assert format_end(-math.inf, ".6g", side) == "-inf"
        assert format_end(math.inf, ".9f", side) == "inf"
        assert format_end(math.nan, ".6g", side) == "nan"
