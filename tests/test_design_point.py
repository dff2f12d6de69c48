"""A gain map's design point (GainMap.paper_point_spectral_radius,
paper_point_proved) by its own one-cell certificate (analysis.polypoint).

References, none produced by the code under test: the dominant root of the
closed-form coefficients (symbolic's characteristic_coefficients) in 40-digit
mpmath (polyroots up to degree 3; above it mpmath's Newton from the dominant
eigenvalue of symbolic.plant_arrays' matrix, whose eigenvalues also show that
root is the dominant one, to 1e-9); polynomials built from known roots; the
map's own route on the same one cell (analysis.spectral._spectral_radius with
verdict=True, the former design-point code), which the certificate must never
prove less than.
"""

import math
import zlib

import mpmath
import numpy as np
import pytest

from analysis import gainmap, polypoint
from analysis.gainmap import gain_map
from analysis.polypoint import point_radius, point_verdict
from analysis.spectral import _resolve, _spectral_radius
from models.params import paper_design
from symbolic.plants import characteristic_coefficients, plant_arrays

PAPER = [("rcm", "perfect"), ("rcm", "human"), ("path", "perfect"), ("path", "human")]
T = paper_design("path", "perfect")["servo_period"]


def _mp_rho(task, user, p):
    """40-digit dominant modulus of the closed-form coefficients (docstring)."""
    kw = {k: v for k, v in p.items()}
    coef = np.asarray(characteristic_coefficients(task, user, method="structure", **kw),
                      dtype=float)
    with mpmath.workdps(40):
        c = [mpmath.mpf(float(v)) for v in coef]
        while len(c) > 1 and c[-1] == 0:
            c.pop()
        if len(c) == 1:
            return mpmath.mpf(0)
        if len(c) <= 4:
            return max(abs(r) for r in mpmath.polyroots(c, maxsteps=100, extraprec=100))
        lam = np.linalg.eigvals(np.asarray(plant_arrays(task, user, **kw).A))
        lam = lam[np.argsort(-np.abs(lam))]
        # the dominant eigenvalue is separated from the next (else no test)
        assert abs(lam[0]) - abs(lam[2 if abs(lam[0].imag) > 1e-9 else 1]) > 1e-6
        z0 = complex(lam[0])
        r = mpmath.findroot(lambda z: mpmath.polyval(c, z), mpmath.mpc(z0.real, z0.imag))
        assert abs(complex(r) - z0) < 1e-8  # the same root
        return abs(r)


@pytest.mark.parametrize("task,user", PAPER)
def test_readme_design_points_against_40_digit_roots(task, user):
    p = _resolve(task, user, {})  # the README maps' design points: the paper's
    got = point_verdict(task, user, p)
    assert got is not None  # certified and proved by the one-cell route
    rho, stable = got
    ref = _mp_rho(task, user, p)
    assert abs(rho - float(ref)) <= 1e-12 * max(1.0, float(ref))
    assert stable == bool(ref < 1)
    # the map's route on the same cell: the same radius and proof
    r_o, _, _, _, v = _spectral_radius(task, user, verdict=True, **p)
    assert bool(v.proved) and bool(v.stable) == stable
    assert abs(float(r_o) - rho) <= 1e-12


def _design(rng, task, user, kind):
    """Fixed keywords of a random design (whole-tick timing; an operator arm,
    a force filter or a rendered mass for ``kind``)."""
    N = int(rng.integers(2, 11)) if rng.random() < 0.5 else 1
    f = dict(servo_delay=int(rng.integers(0, 4)) * T, sensor_period=N * T,
             sensor_latency=int(rng.integers(0, 3)) * N * T,
             c_tau=float(rng.uniform(0.0, 0.9)))
    if user == "human":
        f.update(human_delay=int(rng.integers(0, 50)) * T,
                 human_gain=paper_design(task, user)["human_gain"] * float(
                     rng.uniform(0.0, 4.0)))
    if kind == "arm":
        f.update(arm_mass=float(rng.uniform(0.5, 3.0)),
                 arm_damping=float(rng.uniform(2.0, 50.0)),
                 arm_stiffness=float(rng.uniform(100.0, 1000.0)))
    elif kind == "filter":
        f["force_filter_hz"] = float(rng.uniform(2.0, 40.0))
    elif kind == "mass":
        f["virtual_mass"] = float(rng.uniform(0.1, 2.0))
    return f


@pytest.mark.parametrize("task,user", PAPER)
def test_random_design_points_against_references(task, user):
    # gain_map's design point on random designs of every kind (2 x 2 maps):
    # plain and with an arm (the one-cell certificate), a force filter and a
    # rendered mass (no closed form: the map's eigenvalue route and Stein)
    rng = np.random.default_rng(zlib.crc32(f"point {task}/{user}".encode()))
    F0, kd0 = paper_design(task, user)["force"], paper_design(task, user)["k_d"]
    kinds = ("plain", "arm", "filter", "mass") if user == "human" else (
        "plain", "plain", "filter", "mass")
    n_own = 0
    for kind in kinds * 2:
        fixed = _design(rng, task, user, kind)
        m = gain_map(task, user, x=("force", 0.5 * F0, 2.0 * F0, 2),
                     y=("k_d", 0.5 * kd0, 1.5 * kd0, 2), boundary=False, **fixed)
        p = _resolve(task, user, dict(fixed, force=F0, k_d=kd0))
        r_o, _, _, _, v = _spectral_radius(task, user, verdict=True, **p)
        # never less proved than the map's route, the same verdict
        assert m.paper_point_proved >= bool(v.proved)
        if m.paper_point_proved:
            assert m.paper_point_stable == bool(v.stable)
        if bool(v.radius_certified):
            assert abs(m.paper_point_spectral_radius - float(r_o)) <= 1e-12 * max(
                1.0, float(r_o))
        lam = np.linalg.eigvals(np.asarray(plant_arrays(task, user, **p).A))
        rho_eig = float(np.max(np.abs(lam)))
        assert abs(m.paper_point_spectral_radius - rho_eig) <= 1e-9 * max(1.0, rho_eig)
        n_own += point_verdict(task, user, p) is not None
    assert n_own >= 2  # the one-cell certificate took part


def test_near_boundary_design_points_prove_only_what_holds():
    # k_d within 1e-12..1e-5 (relative) of the exact stable set's upper end
    # (analysis.stability) at the paper force: |rho - 1| from ~1e-13 to ~1e-6;
    # axes force x c_tau, so the design point is k_d itself
    from analysis.stability import stable_kd_intervals

    seen = set()
    for task, user in (("path", "perfect"), ("rcm", "perfect"), ("path", "human")):
        p = paper_design(task, user)
        hi = stable_kd_intervals(task, user, **{k: v for k, v in p.items()
                                                if k != "k_d"}).intervals[0][1]
        for d in (-1e-5, -1e-7, -1e-12, 1e-12, 1e-7, 1e-5):
            kd = hi * (1.0 + d)
            m = gain_map(task, user, x=("force", 0.5 * p["force"], 2.0 * p["force"], 2),
                         y=("c_tau", 0.1, 0.5, 2), boundary=False, k_d=kd)
            q = _resolve(task, user, dict(k_d=kd))
            _, _, _, _, v = _spectral_radius(task, user, verdict=True, **q)
            assert m.paper_point_proved >= bool(v.proved)
            if m.paper_point_proved:  # against the 40-digit root
                with mpmath.workdps(40):
                    ref = _mp_rho(task, user, q)
                    assert m.paper_point_stable == bool(ref < 1)
                    assert abs(m.paper_point_spectral_radius - float(ref)) <= 1e-12
            own = point_verdict(task, user, q)
            if own is not None:  # the one-cell route proves only past the tolerance
                assert abs(own[0] - 1.0) > 1e-9
                seen.add("own")
            else:
                seen.add("route")
    assert seen == {"own", "route"}  # both sides of the tolerance were met


def test_off_grid_design_point_raises_for_the_maps_nan():
    # a servo delay of 1.35 ticks: the model's ValueError (gain_map reports
    # such a design point as NaN, not proved); the one-cell certificate
    # proves nothing there and leaves the error to the map's route
    p = _resolve("path", "perfect", dict(servo_delay=0.0045))
    assert point_verdict("path", "perfect", p) is None
    with pytest.raises(ValueError, match="servo_delay"):
        gainmap._design_point("path", "perfect", "auto", p)


@pytest.mark.parametrize("task,user", PAPER)
def test_map_cells_do_not_depend_on_the_design_point_route(task, user, monkeypatch):
    # the README map's axes, 24 x 24 cells: every output array bitwise the
    # same with the one-cell certificate and with the former one-cell call of
    # the map's route (point_verdict refused), the design point's radius to
    # 1e-12 and its proof the same
    from _programs import program

    mod = program("gain_map.py")
    x, y = mod.default_axes(task, user, 24)
    sp = mod.default_spacing(task, y)
    new = gain_map(task, user, x=x, y=y, y_spacing=sp, boundary=False)
    monkeypatch.setattr(polypoint, "point_verdict", lambda *a, **k: None)
    old = gain_map(task, user, x=x, y=y, y_spacing=sp, boundary=False)
    for name in ("stable", "proved", "spectral_radius", "convergence_time_s", "step_s"):
        a, b = getattr(new, name), getattr(old, name)
        assert a.tobytes() == b.tobytes(), name
    assert new.method == old.method
    assert new.paper_point_proved and old.paper_point_proved
    assert abs(new.paper_point_spectral_radius - old.paper_point_spectral_radius) <= 1e-12


def _from_roots(roots):
    """Monic real coefficients (highest power first) of the given roots."""
    c = np.real(np.poly(roots))
    c[0] = 1.0
    return c


def _sparse(c):
    cols = np.flatnonzero(c != 0.0)
    return c[cols], cols, len(c) - 1


def test_point_radius_of_known_roots():
    # all-roots route (degree 5) and the outer route (degree 30: a delay line
    # z^27 (z - 0.95) (z^2 - 0.8 z + 0.3) + small tail)
    r = [0.93, -0.5, 0.2 + 0.6j, 0.2 - 0.6j, 0.05]
    rho, ok = point_radius(*_sparse(_from_roots(r)))
    assert ok and abs(rho - 0.93) <= 1e-14
    top = np.polymul([1.0, -0.95], [1.0, -0.8, 0.3])
    c = np.concatenate([top, np.zeros(27)])
    c[-1] = 1e-6
    cv, cols, nd = _sparse(c)
    rho, ok = point_radius(cv, cols, nd)
    with mpmath.workdps(40):
        ref = max(abs(z) for z in mpmath.polyroots([mpmath.mpf(float(v)) for v in c],
                                                   maxsteps=200, extraprec=200))
    assert ok and abs(rho - float(ref)) <= 1e-13


def test_point_radius_refuses_what_it_cannot_prove():
    # a near-double dominant root (discs overlap): not certified
    cv, cols, nd = _sparse(_from_roots([0.9, 0.9 + 1e-10, -0.3]))
    rho, ok = point_radius(cv, cols, nd)
    assert not ok and math.isnan(rho)
    # the top part's root 0.5 is not the dominant one (20 roots of modulus 0.9
    # on a ring): its disc holds a root, but the count below it finds them
    # outside, so it is not taken (a radius of 0.5 would be a false one)
    c = np.polymul([1.0, -0.5], np.concatenate([[1.0], np.zeros(19), [-(0.9 ** 20)]]))
    cv, cols, nd = _sparse(c)
    rho, ok = point_radius(cv, cols, nd)
    assert not ok or abs(rho - 0.9) <= 1e-12


def test_design_point_falls_back_where_the_certificate_does_not_prove(monkeypatch):
    # the unit root of k_d = 0 (path/perfect: p = z^(n-1) (z - 1), rho = 1
    # exactly): the one-cell route proves nothing there; the map's route proves
    # the verdict by the exact root at z = 1 (symbolic's beta_m has the factor k_d)
    p = _resolve("path", "perfect", dict(k_d=0.0))
    assert point_verdict("path", "perfect", p) is None
    rho, proved = gainmap._design_point("path", "perfect", "auto", p)
    assert rho == 1.0 and proved
    # method="eigvals": the map's eigenvalue route and its Stein certificate
    p = _resolve("rcm", "perfect", {})
    rho, proved = gainmap._design_point("rcm", "perfect", "eigvals", p)
    lam = np.linalg.eigvals(np.asarray(plant_arrays("rcm", "perfect", **p).A))
    assert proved and abs(rho - float(np.max(np.abs(lam)))) <= 1e-12


def test_rouche_top_count_against_the_roots():
    # z^e T + b with T of degree 2-3 and e = 20-30: the count in |w| < R that
    # Rouche against the top part claims equals the number of numpy roots of
    # modulus below R (degree <= 33, every root farther than 1e-6 from the
    # circle: numpy's roots are good to ~1e-10 there); it claims for some radii
    rng = np.random.default_rng(5)
    claimed = 0
    for _ in range(40):
        d = int(rng.integers(2, 4))
        e = int(rng.integers(20, 31))
        T = np.real(np.poly(rng.uniform(-0.99, 0.99, d)))
        c = np.concatenate([T, np.zeros(e)])
        c[-1] = float(rng.uniform(-1e-3, 1e-3))
        cv, cols, nd = _sparse(c)
        exps = [nd - int(k) for k in cols]
        mods = np.abs(np.roots(c))
        for R in np.linspace(0.3, 1.2, 10):
            if np.min(np.abs(mods - R)) < 1e-6:
                continue
            true = int(np.count_nonzero(mods < R))
            args = (list(cv), exps, nd, 0.0, [float(R)])
            assert not polypoint._rouche_top(*args, true - 1)
            assert not polypoint._rouche_top(*args, true + 1)
            claimed += polypoint._rouche_top(*args, true)
    assert claimed > 100


@pytest.mark.parametrize("name,user", [("circle", "perfect"), ("point", "human"),
                                       ("tube", "perfect")])
def test_fixture_design_points(name, user):
    # fixtures: a closed form (circle, point: the one-cell certificate) and a
    # coupled 2 x 2 loop (tube: no scalar polynomial, the map's eigenvalue
    # route and its Stein certificate) against the map's route on the cell
    from models.fixtures.registry import as_task

    task = as_task(name)
    p0 = paper_design(task, user)
    F0, kd0 = p0["force"], p0["k_d"]
    m = gain_map(task, user, x=("force", 0.5 * F0, 2.0 * F0, 2),
                 y=("k_d", 0.5 * kd0, 1.5 * kd0, 2), boundary=False)
    p = _resolve(task, user, {})
    r_o, _, _, _, v = _spectral_radius(task, user, verdict=True, **p)
    assert m.paper_point_proved and bool(v.proved)
    assert m.paper_point_stable == bool(v.stable)
    assert abs(m.paper_point_spectral_radius - float(r_o)) <= 1e-12
    assert (point_verdict(task, user, p) is not None) == (name != "tube")


def test_point_radius_near_double_root_by_the_rouche_disc():
    # dominant roots 0.95 and 0.95 - 6e-4 among 6 others: the Newton disc of
    # the converged iterate is wider than the tolerance (2 e > 1e-9), the
    # Rouche disc (2 / nd of it) is not; the radius against 40-digit roots of
    # the same coefficients; 4e-4 apart neither disc is narrow enough
    for sep, ok_want in ((6e-4, True), (4e-4, False)):
        roots = [0.95, 0.95 - sep, -0.5, 0.3 + 0.4j, 0.3 - 0.4j, 0.1, -0.2j, 0.2j]
        c = _from_roots(roots)
        cv, cols, nd = _sparse(c)
        cv, cols = list(cv), [int(k) for k in cols]
        exps = [nd - k for k in cols]
        g = 10 * (nd + 1) * np.finfo(float).eps
        z = polypoint._polish(0.95 + 1e-7, cv, exps)
        newton = polypoint._disc(z, cv, [abs(v) for v in cv], exps, nd, g, 0.0, tol=1.0)
        assert 2.0 * newton > 1e-9
        rho, ok = point_radius(cv, cols, nd)
        assert ok == ok_want
        if ok:
            with mpmath.workdps(40):
                ref = max(abs(r) for r in mpmath.polyroots(
                    [mpmath.mpf(float(v)) for v in c], maxsteps=100, extraprec=100))
            assert abs(rho - float(ref)) <= 1e-12
