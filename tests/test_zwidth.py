"""analysis.zwidth: the Z-width maps, checked against the linear model."""

import numpy as np
import pytest

import symbolic
from analysis.passivity import hand_port
from analysis.zwidth import _model_arm, couple_operator, plot_z_width, z_width_map
from models.params import paper_design

from _programs import program


@pytest.mark.parametrize("task", ["path", "rcm"])
@pytest.mark.parametrize("servo_ticks", [0, 1])
def test_model_arm_as_operator_on_the_port(task, servo_ticks):
    """The hand port closed by the model's arm written as an operator on the
    port's velocity, T (c0 z^2 + c1 z + c2)/(z^2 (z - 1)), has the spectral
    radius of symbolic.plant_arrays with the arm keywords (independent
    assembly), to 1e-12."""
    kw = paper_design(task, "human")
    kw.update(human_gain=0.0, human_delay=0.0, k_d=0.1,
              servo_delay=servo_ticks * kw["servo_period"])
    M, B, K = 2.0, 6.45, 300.0
    pa = symbolic.plant_arrays(task, "human", arm_mass=M, arm_damping=B,
                               arm_stiffness=K, **kw)
    rho = np.max(np.abs(np.linalg.eigvals(pa.A)))
    r2 = 0.1 ** 2 if task == "rcm" else 1.0
    got = couple_operator(hand_port(task, "human", **kw),
                          *_model_arm(M, B, K, kw["servo_period"], r2))
    assert got == pytest.approx(rho, rel=1e-12)


@pytest.mark.slow
def test_z_width_passive_port_keeps_every_servo_rate_arm_stable():
    """Path, d = 0, k_d = 0.1: the hand port is positive real, so every
    backward-Euler arm (positive real) is stable, while the model's arm
    (one tick old) is not above about 1.4 kg; with the paper's one servo
    tick the port is not positive real and heavy arms destabilise both."""
    z = z_width_map("path", "human", k_d=0.1, servo_delay=0.0,
                    arm_stiffness=(10.0, 2000.0, 3), arm_mass=(0.1, 5.0, 3))
    assert z.passivity.passive
    assert z.servo_rate_stable.all()
    assert z.model_stable[0].all() and not z.model_stable[-1].any()
    z1 = z_width_map("path", "human", k_d=0.1,
                     arm_stiffness=(10.0, 2000.0, 3), arm_mass=(0.1, 5.0, 3))
    assert not z1.passivity.passive
    assert not z1.servo_rate_stable[-1].any() and z1.servo_rate_stable[0].all()
    axes = plot_z_width(z1)
    assert len(axes) == 2
    import matplotlib.pyplot as plt
    plt.close("all")


def test_z_width_bad_axes():
    with pytest.raises(ValueError, match="arm_mass"):
        z_width_map("path", "human", arm_mass=(3.0, 1.0, 5))
    with pytest.raises(ValueError, match="user"):
        z_width_map("path", "perfect")


# --- the Z-width picture from scripts/gain_map.py --z-width, with the robust
# verdict for every arm of a box (analysis.zwidth.z_width_box)
def _model_rho(task, k_d, M, K, B, **kw):
    import symbolic
    from models.params import paper_design

    d = dict(paper_design(task, "human"), human_gain=0.0, human_delay=0.0, **kw)
    d.update(k_d=k_d, arm_mass=M, arm_stiffness=K, arm_damping=B)
    A = symbolic.plant_arrays(task, "human", kind="closed", **d).A
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def test_z_width_cli_files_and_cells_against_eigenvalues(tmp_path, capsys):
    import json

    tick = ["--sensor-period", repr(1 / 300), "--sensor-latency", repr(1 / 300)]
    assert program("gain_map.py").main(["--task", "path", "--user", "human", "--z-width", *tick,
                             "--k-d", "0.3", "--x", "arm_stiffness", "100", "1000", "3",
                             "--y", "arm_mass", "0.3", "3", "4", "--out", str(tmp_path),
                             "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    for ext in ("png", "csv", "json"):
        assert (tmp_path / f"z_width_path_human.{ext}").stat().st_size > 100
    assert (tmp_path / "z_width.manifest.json").exists()
    rows = (tmp_path / "z_width_path_human.csv").read_text().splitlines()[1:]
    assert len(rows) == 12
    tk = dict(sensor_period=1 / 300, sensor_latency=1 / 300)
    for row in rows:
        K, M, st, r = (float(v) for v in row.split(",")[:4])
        rho = _model_rho("path", 0.3, M, K, 6.45, **tk)
        assert r == pytest.approx(rho, rel=1e-8) and bool(st) == (rho < 1.0)
    lit = js["literature_box"]
    # the box's vertices by eigenvalues: one is unstable (3 kg), so "stable for
    # every arm" must not be claimed
    vert = max(_model_rho("path", 0.3, M, K, 6.45, **tk) for M in (0.5, 3.0)
               for K in (100.0, 1000.0))
    assert vert >= 1.0 and lit["stable"] is False
    assert lit["certified"] is True and lit["box"] == {"arm_mass": [0.5, 3.0],
                                                        "arm_stiffness": [100.0, 1000.0]}


def test_z_width_box_verdict_against_vertex_eigenvalues():
    from analysis.zwidth import z_width_box

    tk = dict(sensor_period=1 / 300, sensor_latency=1 / 300, servo_delay=0.0)
    z = z_width_map("path", "human", k_d=0.1, arm_stiffness=(100.0, 1000.0, 2),
                    arm_mass=(0.2, 0.6, 2), **tk)
    v = z_width_box(z, dict(arm_mass=(0.2, 0.6), arm_stiffness=(100.0, 1000.0)))
    assert v["certified"] and v["stable"] and "stable for every arm" in v["label"]
    assert z.model_stable.all()  # the four vertices, independently by the map
    big = z_width_box(z, dict(arm_mass=(0.2, 30.0), arm_stiffness=(100.0, 1000.0)))
    rho = _model_rho("path", 0.1, 30.0, 100.0, z.arm_damping, **tk)
    assert rho >= 1.0 and big["stable"] is False and "NOT stable" in big["label"]


@pytest.mark.parametrize("args, word", [
    (["--user", "perfect"], "--user human"),
    (["--user", "human", "--x", "force", "1", "2", "3"], "--x"),
    (["--user", "human", "--arm-mass", "1"], "--arm-mass"),
    (["--user", "human", "--arm-damping", "1:2"], "--arm-damping"),
])
def test_z_width_cli_bad_options_exit_2(tmp_path, capsys, args, word):
    with pytest.raises(SystemExit) as exc:
        program("gain_map.py").main(["--task", "path", "--z-width", *args, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert word in capsys.readouterr().err
