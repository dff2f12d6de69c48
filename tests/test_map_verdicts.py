"""Per-cell proofs of the gain maps' verdicts (GainMap.proved, the CSV column
``proved``, the boundary JSON's ``not_proved``, the printout's "N not proved").

References, none produced by the code under test: the exact stable set of
analysis.stability (D-decomposition) for a design on the boundary; 50-digit
mpmath roots of the closed-form coefficients (symbolic.characteristic_coefficients);
closed-loop eigenvalues of symbolic.plant_arrays where they are far from the
unit circle; the sympy linearisation (beta_m has the factor k_d) for the
exact root at z = 1.
"""

import json

import matplotlib

matplotlib.use("Agg")

import mpmath  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from _programs import program  # noqa: E402

from analysis import polyradius  # noqa: E402
from analysis.gainmap import gain_map  # noqa: E402
from analysis.spectral import loop_spectral_radius  # noqa: E402
from models.params import paper_design  # noqa: E402
from symbolic.plants import characteristic_coefficients, plant_arrays  # noqa: E402

#: The path loop without delays, N = 1: p(z) = z - (1 - T a) (degree 1).
N1 = dict(servo_delay=0.0, sensor_period=1 / 300, sensor_latency=0.0)


def _script():
    return program("gain_map.py")


def _mp_radius(coef):
    """Largest root modulus of real coefficients (highest power first), 50 digits."""
    with mpmath.workdps(50):
        c = [mpmath.mpf(float(v)) for v in coef]
        while len(c) > 1 and c[-1] == 0:  # roots at 0
            c.pop()
        if len(c) == 1:
            return mpmath.mpf(0)
        return max(abs(r) for r in mpmath.polyroots(c, maxsteps=200, extraprec=200))


def _kd_boundary(force):
    from analysis import stable_kd_intervals

    s = stable_kd_intervals("path", "perfect", force=force, **N1)
    assert len(s.intervals) == 1 and s.intervals[0][0] == 0.0
    return s.intervals[0][1]


def test_a_cell_on_the_exact_boundary_is_not_proved_and_its_neighbours_are():
    # k_d* from the exact stable set: p(z) = z + (T a - 1) with T a = 2 there,
    # a root on the unit circle (at -1) within the coefficients' rounding
    kd = _kd_boundary(2.0)
    design = dict(paper_design("path", "perfect"), **N1, force=2.0)
    m = gain_map("path", "perfect", x=("force", 1.5, 2.0, 2),
                 y=("k_d", kd, kd * (1 + 1e-12), 2), boundary=False, **N1)
    assert m.x[1] == 2.0 and m.y[0] == kd
    design["k_d"] = kd
    r = _mp_radius(characteristic_coefficients("path", "perfect", **design))
    assert abs(r - 1) < 1e-15  # the reference: on the circle to within rounding
    assert not m.proved[0, 1] and m.n_not_proved >= 1
    assert abs(m.spectral_radius[0, 1] - 1.0) <= 1e-9
    # 1e-12 above the end: |rho - 1| ~ 1e-11, inside the radius' tolerance;
    # the certified count decides it (unstable), as mpmath says
    design["k_d"] = float(m.y[1])
    r_hi = _mp_radius(characteristic_coefficients("path", "perfect", **design))
    assert 0 < r_hi - 1 < 1e-9
    assert m.proved[1, 1] and not m.stable[1, 1]
    # the printout, CSV and JSON say it
    assert f"{m.n_not_proved} not proved" in m.summary() and "not proved" in repr(m)
    rows = m.csv_text().splitlines()
    assert rows[0].split(",")[-1] == "proved"
    assert rows[1 + 1].split(",")[-1] == "0"  # row-major: (k_d*, F = 2) is the 2nd cell
    js = m.boundary_dict()
    assert js["not_proved"]["count"] == m.n_not_proved
    assert [2.0, kd] in js["not_proved"]["cells"]
    assert "not proved" in js["method"]


def test_a_cell_just_inside_the_boundary_is_proved_stable_by_the_count():
    kd = _kd_boundary(2.0) * (1 - 1e-12)
    design = dict(paper_design("path", "perfect"), **N1, force=2.0, k_d=kd)
    r = _mp_radius(characteristic_coefficients("path", "perfect", **design))
    assert 0 < 1 - r < 1e-9  # inside the tolerance of 1, inside the circle
    rho, _, v = loop_spectral_radius("path", "perfect", **{**design, "k_d": [kd]},
                                     verdict=True)
    assert abs(rho[0] - 1) <= 1e-9
    assert v.proved[0] and v.stable[0] and v.n_counted == 1


def _forced_fallback(monkeypatch):
    """Every certificate of the all-roots route refused: each cell falls back."""
    def refuse(cvals, exps, nd, z0, sep0, tol=None, crel=0.0):
        return np.max(np.abs(z0), axis=1), np.zeros(z0.shape[0], dtype=bool)

    monkeypatch.setattr(polyradius, "_certified_radius", refuse)
    monkeypatch.setattr(polyradius, "_allroots_cluster",
                        lambda cvals, exps, nd, crel, croots, bad, r: bad)


def test_forced_fallback_cells_take_their_verdict_from_the_count(monkeypatch):
    _forced_fallback(monkeypatch)
    rng = np.random.default_rng(5)
    rows = []
    for k in range(24):  # dominant roots 0.9-1.1 from the origin, degree 6
        rad = np.concatenate([[rng.uniform(0.9, 1.1)], rng.uniform(0.1, 0.8, 2)])
        ang = rng.uniform(0.1, 3.0, 3)
        z = rad * np.exp(1j * ang)
        if k % 4 == 0:  # a near-double dominant pair
            z[1] = z[0] * (1 + 1e-6)
        rows.append(np.real(np.poly(np.concatenate([z, z.conj()]))))
    rows.append(np.real(np.poly([1j, -1j, 0.5, 0.2, 0.1, 0.3])))  # roots on the circle
    co = np.array(rows)
    rho, nfb, route, v = polyradius._radius_of_coefficients(
        lambda ix: co[ix], (co.shape[0],), 4096, verdict=True)
    assert route == "all roots" and nfb == co.shape[0]
    assert not v["certified"].any()
    ref = [_mp_radius(c) for c in co]
    for i, r in enumerate(ref):
        if abs(r - 1) > 1e-6:
            assert v["proved"][i], i
            assert v["stable"][i] == (r < 1), (i, r)
    assert not v["proved"][-1]  # +-i on the circle: no count decides it
    assert v["n_counted"] == int(np.count_nonzero(v["proved"]))


def _readme_maps():
    mod = _script()
    out = {}
    for task in ("rcm", "path"):
        for user in ("perfect", "human"):
            x, y = mod.default_axes(task, user)
            out[task, user] = (x, y, mod.default_spacing(task, y))
    return out


@pytest.fixture(scope="module")
def readme_maps():
    return {k: (gain_map(k[0], k[1], x=x, y=y, y_spacing=sp, boundary=False), x, y, sp)
            for k, (x, y, sp) in _readme_maps().items()}


def test_readme_maps_every_cell_proved(readme_maps):
    for (task, user), (m, *_) in readme_maps.items():
        assert m.n_not_proved == 0, (task, user, m.method)
        assert "0 of 40000 cells not proved" in m.method
        assert m.paper_point_proved


def test_readme_path_perfect_kd0_row_is_the_exact_unit_root(readme_maps):
    import sympy as sp

    from symbolic.derive import linearise

    # the loop gain has the factor k_d (sympy): no error feedback at k_d = 0
    lin = linearise("path", "perfect")  # (the cone's: the same beta_m, 2 s more)
    kd = next(s for s in lin.beta_m.free_symbols if s.name == "k_d")
    assert sp.simplify(lin.beta_m / kd).subs(kd, 0) != 0  # the factor, once
    assert lin.beta_m.subs(kd, 0) == 0 and lin.beta_h == 0
    ct = next(s for s in lin.beta_m.free_symbols if s.name == "c_tau")
    assert lin.beta_m.subs(ct, 1) == 0  # and the factor c_tau - 1
    m = readme_maps["path", "perfect"][0]
    assert m.y[0] == 0.0
    assert m.proved[0].all() and not m.stable[0].any()
    assert np.all(m.spectral_radius[0] == 1.0)
    assert "200 by the exact root at z = 1" in m.method
    # eigenvalues at two of its cells: a root at 1 (to rounding), the rest at 0
    for F in (float(m.x[0]), float(m.x[-1])):
        kw = dict(paper_design("path", "perfect"), k_d=0.0, force=F)
        ev = np.abs(np.linalg.eigvals(plant_arrays("path", "perfect", kind="closed",
                                                   **kw).A))
        assert abs(ev.max() - 1.0) < 1e-12


@pytest.mark.parametrize("task", ["rcm", "path"])
def test_readme_human_maps_fallback_cells_proved_by_the_count(readme_maps, task):
    m, x, y, spacing = readme_maps[task, "human"]
    X, Y = np.meshgrid(m.x, m.y)
    rho, _, v = loop_spectral_radius(task, "human", force=X, k_d=Y, verdict=True)
    fb = np.argwhere(~v.radius_certified)
    # the maps' near-double pairs (2 each, closing8; rcm's 2 and one of path's
    # are certified since the Rouche discs of analysis.polycluster, path's
    # other since the table's pair intervals, analysis.polypair._pair_cells)
    assert len(fb) <= 4
    if task == "path":  # that cell (force 1.5503, k_d 0.050251): its pair
        # 0.642742 +- 0.002715i, the radius against 40-digit Newton
        i = int(np.argmin(np.abs(m.y - 0.05025125628140704)))
        j = int(np.argmin(np.abs(m.x - 1.550251256281407)))
        assert v.radius_certified[i, j] and v.proved[i, j]
        c = np.asarray(characteristic_coefficients(
            "path", "human", **dict(paper_design("path", "human"), force=float(m.x[j]),
                                    k_d=float(m.y[i]))), float).ravel()
        nd = int(np.flatnonzero(c)[-1])
        with mpmath.workdps(40):
            co = [mpmath.mpf(float(a)) for a in c[: nd + 1]]
            dco = [a * (nd - k) for k, a in enumerate(co[:-1])]
            w = mpmath.mpc(0.642742, 0.002715)
            for _ in range(60):
                w = w - mpmath.polyval(co, w) / mpmath.polyval(dco, w)
            assert abs(float(abs(w)) - 0.642748) < 1e-6
            assert abs(rho[i, j] - float(abs(w))) <= 1e-15
    for i, j in fb:
        assert v.proved[i, j] and m.proved[i, j]
        kw = dict(paper_design(task, "human"), force=float(m.x[j]), k_d=float(m.y[i]))
        ev = np.max(np.abs(np.linalg.eigvals(plant_arrays(task, "human", kind="closed",
                                                          **kw).A)))
        assert abs(ev - 1) > 0.01  # eigenvalues are good to ~1e-8 there: a reference
        assert v.stable[i, j] == (ev < 1) == m.stable[i, j]


def test_eigvals_maps_are_proved_by_stein_certificates_and_say_so(tmp_path, capsys):
    # eigenvalue radii are not certified; the verdicts are proved by the
    # Stein certificates of the closed-loop matrices (analysis.matrix_verdict)
    # except on the k_d = 0 row, whose root at z = 1 is exact (the sympy
    # factor of test_readme_path_perfect_kd0_row_is_the_exact_unit_root: no strict
    # Lyapunov inequality can hold there)
    mod = _script()
    argv = ["--task", "path", "--user", "perfect", "--n", "4", "--method", "eigvals",
            "--out", str(tmp_path), "--no-progress"]
    assert mod.main(argv) == 0
    out = capsys.readouterr().out
    assert "4 not proved" in out and "design point not proved" not in out
    with open(tmp_path / "gain_map_path_perfect.csv") as f:
        rows = f.read().splitlines()
    assert rows[0].endswith(",convergence_time_s,proved")
    head = rows[0].split(",")
    kd_col = head.index("k_d [1]")
    for r in rows[1:]:
        cells = r.split(",")
        assert cells[-1] == ("0" if float(cells[kd_col]) == 0.0 else "1"), r
    with open(tmp_path / "gain_map_path_perfect_boundary.json") as f:
        js = json.load(f)
    assert js["not_proved"]["count"] == 4 and js["not_proved"]["of"] == 16
    assert all(y == 0.0 for _, y in js["not_proved"]["cells"])
    assert "eigenvalues are not certified" in js["method"]
    assert "12 by a certificate of the closed-loop matrix" in js["method"]
    assert js["paper_point_proved"] is True
    assert mod.main(argv + ["--json"]) == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["not_proved"]["count"] == 4


def test_unproved_cells_are_marked_on_the_figure():
    import matplotlib.pyplot as plt

    from analysis.plotting import plot_gain_map

    # eigvals: the k_d = 0 row (root at z = 1 exactly) is not proved
    m = gain_map("path", "perfect", x=("force", 1, 3, 3), y=("k_d", 0.0, 0.3, 3),
                 method="eigvals", boundary=False)
    assert m.n_not_proved == 3 and not m.proved[0].any() and m.proved[1:].all()
    art = plot_gain_map(m)
    assert art["unproved"] is not None and art["unproved"].get_xdata().size == 3
    labels = [t.get_text() for t in art["ax"].get_legend().get_texts()]
    assert "verdict not proved (3 of 9 cells)" in labels
    plt.close("all")
    m2 = gain_map("path", "perfect", x=("force", 1, 3, 3), y=("k_d", 0.01, 0.3, 3),
                  boundary=False)
    assert m2.n_not_proved == 0
    art = plot_gain_map(m2)
    assert art["unproved"] is None
    assert not any("not proved" in t.get_text()
                   for t in art["ax"].get_legend().get_texts())
    plt.close("all")


def test_saved_map_round_trips_through_replot_with_its_proved_column(tmp_path, capsys):
    from analysis.io import dumps
    from analysis.mapfiles import read_gain_map, write_gain_map_tables

    # a map with proved and unproved cells: the exact-boundary row of the
    # first test (k_d* from the exact set) next to proved rows
    kd = _kd_boundary(2.0)
    m = gain_map("path", "perfect", x=("force", 1.5, 2.0, 2), y=("k_d", kd, 0.95, 3), **N1)
    assert 0 < m.n_not_proved < m.proved.size
    paths = write_gain_map_tables(m, tmp_path, "saved")
    back = read_gain_map(paths["csv"])
    with open(paths["csv"]) as f:
        assert back.csv_text() == f.read()
    with open(paths["json"]) as f:
        assert json.loads(dumps(back.boundary_dict())) == json.load(f)
    assert np.array_equal(back.proved, m.proved) and back.n_not_proved == m.n_not_proved
    mod = _script()
    assert mod.main(["--replot", paths["csv"], "--out", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert f"{m.n_not_proved} not proved" in out
    assert (tmp_path / "fig" / "saved.png").stat().st_size > 0
    # a CSV written before the column existed: nothing proved
    with open(paths["csv"]) as f:
        old = "\n".join(r.rsplit(",", 1)[0] for r in f.read().splitlines()) + "\n"
    (tmp_path / "old.csv").write_text(old)
    (tmp_path / "old_boundary.json").write_text((tmp_path / "saved_boundary.json").read_text())
    assert read_gain_map(tmp_path / "old.csv").n_not_proved == m.proved.size
    with pytest.raises(SystemExit) as exc:
        mod.main(["--replot", str(tmp_path / "missing.csv"), "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "--replot" in capsys.readouterr().err


def test_cone_perfect_kd0_is_the_exact_unit_root_too():
    # the cone's closed forms carry the rotation factors times T a: at k_d = 0
    # the same z^(n-1) (z - 1); eigenvalues (the reference) put a root at 1
    m = gain_map("rcm", "perfect", x=("force", 0.1, 0.4, 3), y=("k_d", 0.0, 0.5, 3),
                 boundary=False)
    assert m.proved[0].all() and not m.stable[0].any() and np.all(m.spectral_radius[0] == 1)
    for F in m.x:
        kw = dict(paper_design("rcm", "perfect"), k_d=0.0, force=float(F))
        ev = np.abs(np.linalg.eigvals(plant_arrays("rcm", "perfect", kind="closed", **kw).A))
        assert abs(ev.max() - 1.0) < 1e-12


def test_inexact_closed_form_groups_are_proved_by_the_count():
    # the arm on the lifted path loop: closed-form coefficients rounded to a
    # relative ~2e-11 > 1e-12, so the radius is an eigenvalue one (not
    # certified); the count over that rounding box proves the verdict
    kw = dict(paper_design("path", "human"), human_gain=0.0, human_delay=0.0)
    kd = kw.pop("k_d")
    m = gain_map("path", "human", x=("arm_stiffness", 10.0, 2000.0, 2),
                 y=("arm_mass", 0.05, 5.0, 3), boundary=False, k_d=kd, arm_damping=6.45,
                 **kw)
    assert "too inexact" in m.method or "rounded to a relative" in m.method
    assert m.proved.all()
    for i, M in enumerate(m.y):
        for j, K in enumerate(m.x):
            A = plant_arrays("path", "human", kind="closed", **dict(
                kw, k_d=kd, arm_mass=float(M), arm_stiffness=float(K),
                arm_damping=6.45)).A
            ev = float(np.max(np.abs(np.linalg.eigvals(A))))
            assert abs(ev - 1) > 1e-3  # far from 1: eigenvalues are a reference
            assert m.stable[i, j] == (ev < 1), (M, K, ev)
    assert m.stable.any() and not m.stable.all()


@pytest.mark.parametrize("chunk_cells", [65536, 5])
def test_unit_root_rows_across_chunks(chunk_cells):
    # the verdicts read the rows the routes cached, chunk by chunk: with 5
    # cells a chunk the k_d = 0 row (9 cells) spans chunks; each of its cells
    # has a root at 1 (eigenvalues of plant_arrays' matrix, the reference),
    # proved not stable, rho = 1 exactly; the other cells as eigenvalues say
    m = gain_map("path", "perfect", x=("force", 0.5, 20.0, 9), y=("k_d", 0.0, 0.6, 4),
                 boundary=False, chunk_cells=chunk_cells)
    assert np.all(m.spectral_radius[0] == 1.0) and m.proved.all()
    assert not m.stable[0].any() and "9 by the exact root at z = 1" in m.method
    for i, kd in enumerate(m.y):
        for j, F in enumerate(m.x):
            kw = dict(paper_design("path", "perfect"), k_d=float(kd), force=float(F))
            ev = np.abs(np.linalg.eigvals(plant_arrays("path", "perfect", kind="closed",
                                                       **kw).A)).max()
            assert abs(ev - m.spectral_radius[i, j]) < 1e-9
            assert (ev < 1.0) == m.stable[i, j] or abs(ev - 1.0) < 1e-12


def test_c_tau_1_row_is_the_exact_unit_root():
    # c_tau = 1: beta_m has the factor c_tau - 1 (sympy, above); eigenvalues
    # (the reference) put a root at 1
    m = gain_map("path", "perfect", x=("force", 1.0, 3.0, 2), y=("c_tau", 0.5, 1.0, 2),
                 boundary=False)
    assert m.proved.all() and not m.stable[1].any() and m.stable[0].all()
    for F in m.x:
        kw = dict(paper_design("path", "perfect"), c_tau=1.0, force=float(F))
        ev = np.abs(np.linalg.eigvals(plant_arrays("path", "perfect", kind="closed",
                                                   **kw).A))
        assert abs(ev.max() - 1.0) < 1e-12
