"""analysis.zwidth: the Z-width maps, checked against the linear model."""

import numpy as np
import pytest

import symbolic
from analysis.passivity import hand_port
from analysis.zwidth import _model_arm, couple_operator, plot_z_width, z_width_map
from models.params import paper_design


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
