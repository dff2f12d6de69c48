"""Certified operator boxes with the controller's own dynamics (analysis.robust_ctrl).

References independent of the tick-model family: Jury's conditions on the
cubic of a pure-mass tick loop with a force filter (written out by hand
below from the tick recurrences of symbolic/DERIVATION.md section 13); the
closed-form family of analysis.robust_bnb where it exists (no controller
element); the exact point D-decomposition of single operators
(stable_kd_intervals at a point: plant pencils) on operator grids, as the
necessary side; plant eigenvalues past the boundary.
"""

import numpy as np
import pytest
from _families import arm_mass_family_pair

import symbolic
from analysis import robust_bnb, robust_ctrl, stable_kd_intervals
from analysis.stability import _design

T = 1 / 300


def _rho(task, kd, **kw):
    d = _design(task, "human", kw, func="test", exclude=("k_d",))
    A = symbolic.plant_arrays(task, "human", kind="closed", k_d=np.atleast_1d(kd), **d).A
    return np.max(np.abs(np.linalg.eigvals(A)), axis=-1)


def _end(task, **kw):
    s = stable_kd_intervals(task, "human", **kw)
    return s.intervals[0][1] if s.intervals else 0.0


def test_pure_mass_tick_loop_with_filter_against_jury():
    # no delays, no corrective gain, a pure-mass arm M and a force filter
    # (beta_f = 1 - exp(-2 pi f_c T)): per tick f = -(M/T^2)(e - 2 e[k-1] + e[k-2]),
    # y+ = y + beta_f (f - y), e+ = e - T a g e + T c c_tau y+, so with
    # mu = c c_tau M / T and Ta = T a g:
    #   p(z) = z (z - 1 + beta_f)(z - 1 + Ta) + mu beta_f (z - 1)^2  (times z),
    # Jury (cubic z^3 + a2 z^2 + a1 z + a0): p(1) > 0, p(-1) < 0, |a0| < 1,
    # 1 - a0^2 > |a0 a2 - a1|.
    fc = 10.0
    kw = dict(sensor_period=T, sensor_latency=0.0, servo_delay=0.0, human_delay=0.0,
              human_gain=0.0, force_filter_hz=fc)
    s = stable_kd_intervals("path", "human", arm_mass=(0.05, 1.5), **kw)
    assert s.certified and s.method == "branch and bound"
    d = _design("path", "human", kw, func="test", exclude=("k_d",))
    c, ct = d["c"], d["c_tau"]
    ta = T * c * (1 - ct) * d["force"] * d["error_scale"]   # T a per unit g
    bf = -np.expm1(-2 * np.pi * fc * T)

    def jury(M, Ta):
        mu = c * ct * M / T
        a2, a1, a0 = bf + Ta - 2 + mu * bf, (1 - bf) * (1 - Ta) - 2 * mu * bf, mu * bf
        p1, pm1 = 1 + a2 + a1 + a0, -1 + a2 - a1 + a0
        return (p1 > 0) & (pm1 < 0) & (np.abs(a0) < 1) & (1 - a0**2 > np.abs(a0 * a2 - a1))

    Ms = np.linspace(0.05, 1.5, 146)[:, None]
    grid = np.linspace(1e-9, 2.0, 4001)[None]
    ok = jury(Ms, grid)
    first_bad = np.argmin(ok, axis=1)          # each mass: stable from 0+ up to here
    assert np.all(ok[np.arange(len(Ms)), :1]) and np.all(first_bad > 0)
    lo, hi = grid[0, first_bad - 1], grid[0, first_bad]
    for _ in range(50):                         # bisection of the first failure
        mid = 0.5 * (lo + hi)
        good = jury(Ms[:, 0], mid)
        lo, hi = np.where(good, mid, lo), np.where(good, hi, mid)
    g = lo / ta
    ends = g / (1 + g)
    (piece,) = s.intervals
    assert piece[0] < 1e-9                      # k_d = 0: the integrator's root at z = 1
    assert piece[1] == pytest.approx(ends.min(), abs=1e-8)
    w = s.worst[-1]["operator"]["arm_mass"]
    Mw = np.array([w])
    ref = _end("path", arm_mass=w, **kw)
    assert ref == pytest.approx(piece[1], abs=1e-9)
    # the witness's own Jury boundary
    lo_w, hi_w = np.array([1e-9]), np.array([2.0])
    for _ in range(60):
        mid = 0.5 * (lo_w + hi_w)
        good = jury(Mw, mid)
        lo_w, hi_w = np.where(good, mid, lo_w), np.where(good, hi_w, mid)
    gw = lo_w[0] / ta
    assert gw / (1 + gw) == pytest.approx(piece[1], abs=1e-8)


def test_tick_family_equals_the_closed_form_without_controller():
    # without controller elements both families exist: the tick-model one
    # (determinants, rounding bounded by verified_det) against the closed form's
    # coefficients at every Chebyshev node, within a tenth of its allowance
    f1, f2 = arm_mass_family_pair()
    ops = {"arm_mass": f1._phys(0, robust_bnb._cheb_nodes(f1.n1))}
    a1, b1, _, _ = f1._node_values(ops)
    a2, b2, ea2, eb2 = f2._node_values(ops)
    assert np.all(np.abs(a1 - a2) <= 0.1 * ea2) and np.all(np.abs(b1 - b2) <= 0.1 * eb2)
    assert ea2.max() < 1e-10 and eb2.max() < 1e-10
    # and the same certified end from both
    r = [robust_bnb.certify_piece(f, 0.0, 0.1942, True, None, None, 1e-8) for f in (f1, f2)]
    assert r[0]["certified"] and r[1]["certified"]
    assert r[1]["hi"] == pytest.approx(r[0]["hi"], abs=1e-10)


def test_tick_family_products_equal_the_interpolated_family():
    # the Chebyshev coefficients multiplied out from the N affine tick
    # factors (no grid) against the independent route: the tick model's
    # values at the (N + 1)^d Chebyshev nodes, transformed by the DCT
    # (analysis.robust_bnb._Family._chebyshev); both within their bounds
    # (the product route's is rigorous since audit13, the grid route's
    # estimated from two evaluations)
    d = _design("path", "human", dict(force_filter_hz=20.0, arm_damping=10.0,
                                      arm_stiffness=300.0), func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 3.0), "human_gain": (150.0, 600.0)}
    f = robust_ctrl._TickFamily("path", "human", d, tuple(box), box)
    Ca, Cb, ea, eb = robust_ctrl._TickFamily._chebyshev(f)
    Ia, Ib, ia, ib = robust_bnb._Family._chebyshev(f)
    assert Ca.shape == Ia.shape == (66, f.K_full)        # C(10 + 2, 2) terms
    assert np.all(np.abs(Ca - Ia).sum(axis=0) <= ea + ia)
    assert np.all(np.abs(Cb - Ib).sum(axis=0) <= eb + ib)
    assert np.abs(Ca).sum() > 1.0 and ea.max() < 1e-8 and eb.max() < 1e-8


def test_interior_worst_operator_with_virtual_mass_on_the_lifted_loop():
    # the paper's lifted path, 0.5 kg of virtual mass, arm 0.5-1.5 kg at
    # 2 N s/m, 100 N/m: the boundary is set inside the mass range
    kw = dict(virtual_mass=0.5, arm_damping=2.0, arm_stiffness=100.0)
    s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.5), **kw)
    assert s.certified and s.method == "branch and bound"
    assert "tick model's determinants" in s.note
    ((lo, hi),) = s.intervals
    w = s.worst[-1]["operator"]["arm_mass"]
    assert 0.9 < w < 1.3
    ends = [_end("path", arm_mass=M, **kw) for M in np.linspace(0.5, 1.5, 11)]
    assert hi <= min(ends) + 1e-9                      # necessary side
    assert min(ends[0], ends[-1]) > hi + 1e-6           # the vertices alone miss it
    assert _end("path", arm_mass=w, **kw) == pytest.approx(hi, abs=1e-9)
    assert _rho("path", hi + 1e-5, arm_mass=w, **kw)[0] > 1.0
    assert _rho("path", hi - 1e-5, arm_mass=w, **kw)[0] < 1.0


@pytest.mark.parametrize("task, kw, box", [
    # the cone lifted (camera every 10 ticks) with the operator, no controller
    ("rcm", dict(sensor_period=10 * T), dict(human_gain=(0.1, 0.4))),
    # the cone lifted with a force filter and an arm
    ("rcm", dict(sensor_period=10 * T, force_filter_hz=5.0, arm_damping=0.5),
     dict(arm_mass=(0.01, 0.05))),
    # the cone lifted with the turning velocity loop and virtual mass
    ("rcm", dict(sensor_period=10 * T, velocity_bandwidth_hz=12.0, virtual_mass=0.005),
     dict(arm_mass=(0.5, 1.0))),
    # the paper's cone (tick rate) with a 2 Hz filter over the literature's arms
    ("rcm", dict(force_filter_hz=2.0),
     dict(arm_mass=(0.5, 3.0), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0))),
    # the tick-rate path with a 5 Hz filter over the literature's arms
    ("path", dict(sensor_period=T, sensor_latency=T, force_filter_hz=5.0),
     dict(arm_mass=(0.5, 3.0), arm_damping=(2.0, 50.0), arm_stiffness=(100.0, 1000.0))),
])
def test_cone_and_tick_rate_boxes_against_point_sets(task, kw, box):
    s = stable_kd_intervals(task, "human", **kw, **box)
    assert s.certified and "branch and bound" in s.method
    ((lo, hi),) = s.intervals
    axes = list(box)
    grid = np.array(np.meshgrid(*[np.linspace(*box[a], 3 if len(box) > 1 else 5)
                                  for a in axes], indexing="ij")).reshape(len(axes), -1).T
    for row in grid:
        assert hi <= _end(task, **kw, **dict(zip(axes, row))) + 1e-9
    w = s.worst[-1]["operator"]
    assert _end(task, **kw, **w) == pytest.approx(hi, abs=1e-9)


def test_a_failed_structure_check_is_not_certified(monkeypatch):
    # the tick model made to depend on k_d: p is no longer affine in g, the
    # family is refused with that reason and the result is sampled
    real = robust_ctrl._tick

    def bent(task, user, design, op, k_d):
        M, b, c, st, s, extra = real(task, user, design, op, k_d)
        M = M.copy()
        M[0, 0] += 1e-3 * k_d
        return M, b, c, st, s, extra

    monkeypatch.setattr(robust_ctrl, "_tick", bent)
    s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.0), force_filter_hz=10.0,
                            arm_damping=2.0, arm_stiffness=100.0)
    assert s.method == "sampled operators" and not s.certified
    assert "depends on k_d" in s.note and "NOT certified" in s.describe()


def test_certified_propagates_to_margins_gate_and_maps(tmp_path):
    # the tick-rate path with a 10 Hz filter over 0.5-1 kg: margins, the
    # gate and a gain map call the robust layer and now say certified
    from analysis import gain_map, margins
    from analysis.gate import check_design, load_designs

    kw = dict(sensor_period=T, sensor_latency=T, force_filter_hz=10.0)
    s = stable_kd_intervals("path", "human", arm_mass=(0.5, 1.0), **kw)
    assert s.certified
    ((_, hi),) = s.intervals
    m = margins("path", "human", k_d=0.3, arm_mass=(0.5, 1.0), **kw)
    assert m.certified and m.stable and m.kd_max == hi
    g = 0.3 / 0.7
    assert m.gain_margin == pytest.approx(hi / (1 - hi) / g, rel=1e-12)
    f = tmp_path / "box.toml"
    f.write_text(
        "[[design]]\nname = 'filt'\ntask = 'path'\nuser = 'human'\nk_d = 0.3\n"
        f"sensor_period = {T!r}\nsensor_latency = {T!r}\nforce_filter_hz = 10.0\n"
        "arm_mass = [0.5, 1.0]\n[design.requirements]\nmin_gain_margin = 2.0\n")
    (d,) = load_designs(str(f)).designs
    c = check_design(d)
    assert c.passed and c.gain_margin == pytest.approx(m.gain_margin, rel=1e-9)
    gm = gain_map("path", "human", x=("force", 1.0, 4.0, 2), y=("k_d", 0.0, 0.5, 3),
                  arm_mass=(0.5, 1.0), **kw)
    assert gm.certified is True and "NOT certified" not in gm.box_note


def test_cone_rotation_factors_do_not_depend_on_k_d():
    # why the lifted cone's family is affine in g (the brief of issue 13
    # supposed otherwise): kappa(A) = cos((A + 1/2) alpha) sin(alpha/2)/(alpha/2),
    # alpha = c F T, has no k_d (symbolic.derive.rotating_frame)
    from models.params import paper_design

    d = paper_design("rcm", "human")
    kw = {k: d[k] for k in ("c", "c_tau", "force", "servo_period", "servo_delay",
                            "human_gain", "human_delay")}
    km0, kh0 = symbolic.plants.rotation_factors("rcm", "human", k_d=0.0, sensor_period=10 * T,
                                                **kw)
    alpha = d["c"] * d["force"] * d["servo_period"]
    age = round(d["servo_delay"] / T) + np.arange(10)
    ref = np.cos((age + 0.5) * alpha) * np.sin(alpha / 2) / (alpha / 2)
    assert np.allclose(km0, ref, rtol=1e-12, atol=0)
    for kd in (0.3, 0.9):
        km, kh = symbolic.plants.rotation_factors("rcm", "human", k_d=kd,
                                                  sensor_period=10 * T, **kw)
        assert np.array_equal(km, km0) and np.array_equal(kh, kh0)


@pytest.mark.slow  # 6-7 s: ~90 simulator runs of 6 s on the lifted loop
def test_filtered_lifted_box_in_the_simulator():
    # the paper's lifted path with a 5 Hz filter over the README's arm box:
    # every operator class (vertices, interior, switching, drift, jumps, the
    # worst periodic switching) decays 0.01 inside the certified set; the
    # worst operator grows 0.01 outside it
    from analysis.operator_validation import validate_box

    v = validate_box(dict(arm_mass=(0.5, 1.5), arm_damping=(2.0, 50.0),
                          arm_stiffness=(100.0, 1000.0)),
                     design=dict(force_filter_hz=5.0, sensor_period=10 * T,
                                 sensor_latency=10 * T),
                     margin=0.01, n_random=4, n_each=2, duration=6.0)
    assert v.certificate["certified"] and v.certificate["method"] == "branch and bound"
    assert v.stable_inside and v.unstable_outside
    assert max(g["late_initial"] for g in v.ratio_inside.values()) < 0.05
    assert v.ratio_outside["late_initial"] > 10


def test_rank_one_route_equals_one_lu_per_operator():
    # the tick data from one LU per point and the matrix determinant lemma
    # (the operator's rank-one factors read off the tick matrices) against
    # one determinant and solve per reference operator
    d = _design("path", "human", dict(force_filter_hz=20.0), func="test", exclude=("k_d",))
    box = {"arm_mass": (0.5, 3.0), "arm_stiffness": (100.0, 1000.0), "human_gain": (150.0, 600.0)}
    f = robust_ctrl._TickFamily("path", "human", d, tuple(box), box)
    assert f._rank1 is not None
    fast = f._circle_data(0.1)
    f._rank1, f._tables = None, {}
    slow = f._circle_data(0.1)
    for x, y in ((fast[1], slow[1]), (fast[2], slow[2])):
        assert np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(y))
