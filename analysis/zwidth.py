r"""The operator's Z-width picture: arm mass against arm stiffness (issue 13).

At a given ``k_d`` (and arm damping), which arms does the fixture stay
stable with?  Two maps over (arm stiffness ``K``, arm mass ``M``):

``model``
    the linear model's arm (:func:`symbolic.plant_arrays` with
    ``arm_mass``, ``arm_damping``, ``arm_stiffness``, ``K_h = 0``), through
    :func:`analysis.gainmap.gain_map`: the force from backward differences of
    the error sampled at the tick, ``f[k] = -r^2 (M e'' + B e' + K e)[k]``,
    which in terms of the hand port's velocity ``y`` (:mod:`analysis.passivity`)
    is ``Z(z) = r^2 T (c_0 z^2 + c_1 z + c_2) / (z^2 (z - 1))``: strictly
    proper, so *not* a positive-real operator (it acts on the velocity one
    tick old);
``servo_rate``
    the same mass-spring-damper acting on the current tick's velocity,
    backward Euler ``Z(z) = r^2 (M (1 - z^-1)/T + B + K T/(1 - z^-1))``:
    positive real, so the whole map is stable whenever the hand port is
    positive real (the passivity criterion's claim, checked here cell by
    cell by the coupled loop's eigenvalues).

Compute here, draw in :func:`plot_z_width`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ZWidth", "z_width_map", "plot_z_width", "couple_operator"]


def _lift(a, b, c, d, N):
    """Lift a SISO tick-rate system to ``N`` inputs/outputs."""
    A = np.linalg.matrix_power(a, N)
    B = np.hstack([np.linalg.matrix_power(a, N - 1 - l) @ b for l in range(N)])
    C = np.vstack([c @ np.linalg.matrix_power(a, i) for i in range(N)])
    D = np.zeros((N, N))
    for i in range(N):
        D[i, i] = d[0, 0]
        for l in range(i):
            D[i, l] = (c @ np.linalg.matrix_power(a, i - l - 1) @ b)[0, 0]
    return A, B, C, D


def couple_operator(port, num, den):
    """Spectral radius of the hand port with the operator ``f = -Z(q) y``
    (``Z = num/den`` in ``z``, highest power first, proper; run at the servo
    rate and lifted to the port's frame)."""
    from scipy.signal import tf2ss

    a, b, c, d = _lift(*tf2ss(num, den), port.ticks)
    N = port.ticks
    S = np.linalg.inv(np.eye(N) + port.D @ d)
    Cy = S @ np.hstack([port.C, -port.D @ c])
    F = -(np.hstack([np.zeros((c.shape[0], port.A.shape[0])), c]) + d @ Cy)
    top = np.hstack([port.A, np.zeros((port.A.shape[0], a.shape[0]))]) + port.B @ F
    bot = np.hstack([np.zeros((a.shape[0], port.A.shape[0])), a]) + b @ Cy
    return float(np.max(np.abs(np.linalg.eigvals(np.vstack([top, bot])))))


def _servo_rate_arm(M, B, K, T, r2):
    """Backward-Euler ``r^2 (M (z - 1)/(T z) + B + K T z/(z - 1))`` as
    ``(num, den)``: over ``T z (z - 1)``."""
    num = r2 * (M * np.polymul([1.0, -1.0], [1.0, -1.0]) + B * T * np.array([1.0, -1.0, 0.0])
                + K * T * T * np.array([1.0, 0.0, 0.0]))
    den = T * np.array([1.0, -1.0, 0.0])
    return num, den


def _model_arm(M, B, K, T, r2):
    """The linear model's arm as an operator on the port's velocity:
    ``T (c0 z^2 + c1 z + c2) / (z^2 (z - 1))``."""
    c0 = r2 * (M / T**2 + B / T + K)
    c1 = -r2 * (2.0 * M / T**2 + B / T)
    c2 = r2 * M / T**2
    return T * np.array([c0, c1, c2]), np.array([1.0, -1.0, 0.0, 0.0])


@dataclass(frozen=True)
class ZWidth:
    """Arm mass x arm stiffness stability maps (see the module docstring).

    Attributes
    ----------
    arm_stiffness, arm_mass : ndarray
        Axes (N/m, kg; on the cone at the hand, lever arm ``r``).
    model_stable, servo_rate_stable : ndarray of bool, shape (n_mass, n_stiffness)
    model_radius, servo_rate_radius : ndarray
    passivity : analysis.passivity.Passivity
        The hand port's result at this design.
    arm_damping, k_d : float
    """

    task: str
    user: str
    k_d: float
    arm_damping: float
    arm_stiffness: np.ndarray
    arm_mass: np.ndarray
    model_stable: np.ndarray
    model_radius: np.ndarray
    servo_rate_stable: np.ndarray
    servo_rate_radius: np.ndarray
    passivity: object
    parameters: dict


def z_width_map(task, user, *, k_d=None, arm_stiffness=(10.0, 2000.0, 25),
                arm_mass=(0.05, 5.0, 25), arm_damping=6.45, **design):
    """Stability over arm mass and stiffness at one ``k_d``.

    Parameters
    ----------
    task, user : str
        As for :func:`symbolic.plant_arrays`; ``user`` must be "human" (the
        arm is the operator's); ``human_gain`` defaults to 0 here (the
        passive arm alone).
    k_d : float, optional
        Default the paper's.
    arm_stiffness, arm_mass : tuple (lo, hi, n)
        Axes (linear; N/m and kg; ``n`` in [2, 400]).
    arm_damping : float
        N s/m (van Beek et al. 2015: 6.45).
    **design
        Other model keywords (default :func:`models.params.paper_design`).

    Returns
    -------
    ZWidth
    """
    from models.params import paper_design

    from .gainmap import gain_map
    from .passivity import hand_port, passivity

    if user != "human":
        raise ValueError(f"user={user!r} is not allowed (allowed: 'human'; the arm is "
                         f"the operator's)")
    for name, ax in (("arm_stiffness", arm_stiffness), ("arm_mass", arm_mass)):
        if not (isinstance(ax, tuple) and len(ax) == 3 and 0 <= ax[0] < ax[1]
                and isinstance(ax[2], int) and 2 <= ax[2] <= 400):
            raise ValueError(f"{name}={ax!r} must be (lo, hi, n) with 0 <= lo < hi and "
                             f"n an integer in [2, 400]")
    kw = paper_design(task, user)
    kw.update(human_gain=0.0, human_delay=0.0)
    kw.update(design)
    if k_d is not None:
        kw["k_d"] = k_d
    kd = kw.pop("k_d")
    gm = gain_map(task, user, x=("arm_stiffness", *arm_stiffness),
                  y=("arm_mass", *arm_mass), boundary=False, k_d=kd,
                  arm_damping=arm_damping, **kw)
    xs, ys = np.asarray(gm.x, dtype=float), np.asarray(gm.y, dtype=float)
    model_rho = np.asarray(gm.spectral_radius, dtype=float)
    port_kw = {k: v for k, v in kw.items() if k not in ("arm_mass", "arm_stiffness",
                                                         "arm_damping")}
    port = hand_port(task, user, k_d=kd, **port_kw)
    pas = passivity(task, user, k_d=kd, kd_grid=2, **port_kw)
    T = float(kw["servo_period"])
    r2 = float(kw.get("lever_arm", 0.1)) ** 2 if task == "rcm" else 1.0
    sr = np.empty((ys.size, xs.size))
    for i, M in enumerate(ys):
        for j, K in enumerate(xs):
            sr[i, j] = couple_operator(port, *_servo_rate_arm(M, arm_damping, K, T, r2))
    # the servo-rate arm's spring and mass leave modes at z = 1 (position);
    # count a cell unstable only past rounding
    return ZWidth(task=task, user=user, k_d=float(kd), arm_damping=float(arm_damping),
                  arm_stiffness=xs, arm_mass=ys, model_stable=model_rho < 1.0,
                  model_radius=model_rho, servo_rate_stable=sr <= 1.0 + 1e-9,
                  servo_rate_radius=sr, passivity=pas, parameters=dict(kw, k_d=kd))


def plot_z_width(result, axes=None):
    """Two panels: the model's arm and the servo-rate passive arm (stable
    cells light, unstable dark), with the arm ranges of the literature
    (0.5-3 kg, 100-1000 N/m) and the van Beek et al. 2015 arm."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Rectangle

    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 5.4), sharey=True)
        fig.subplots_adjust(top=0.80, wspace=0.08)
    cmap = ListedColormap(["#b2182b", "#d1e5f0"])
    x, y = result.arm_stiffness, result.arm_mass
    p = result.passivity
    verdict = ("hand port positive real: every passive servo-rate operator stable"
               if p.passive else f"hand port NOT positive real ({p.reason.split(':')[0]})")
    for ax, st, title in ((axes[0], result.model_stable,
                           "model's arm (position samples one tick old)"),
                          (axes[1], result.servo_rate_stable,
                           "passive arm at the servo rate (backward Euler)")):
        ax.pcolormesh(x, y, st.astype(float), cmap=cmap, vmin=0, vmax=1, shading="nearest")
        if not st.all() and st.any():
            ax.contour(x, y, st.astype(float), levels=[0.5], colors="k", linewidths=1.2)
        ax.add_patch(Rectangle((100, 0.5), 900, 2.5, fill=False, ls="--", ec="k"))
        ax.plot([135.0], [0.554], "k*", ms=10, label="van Beek et al. 2015")
        ax.set_xlabel(f"arm stiffness ({'N/m' if result.task == 'path' else 'N/m at the hand'})")
        ax.set_title(f"{title}\nstable {100 * st.mean():.0f} % (light), unstable dark",
                     fontsize=9)
    axes[0].set_ylabel("arm mass (kg)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].figure.suptitle(
        f"{result.task}/{result.user} Z-width, k_d = {result.k_d:g}, arm damping "
        f"{result.arm_damping:g} N s/m, servo delay "
        f"{result.parameters['servo_delay'] * 1e3:.3g} ms\n{verdict}", fontsize=9, y=0.99)
    return axes
