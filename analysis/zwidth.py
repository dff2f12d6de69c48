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

from dataclasses import dataclass

import numpy as np

__all__ = ["ZWidth", "z_width_map", "plot_z_width", "couple_operator", "z_width_box",
           "LITERATURE_BOX"]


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
    rate and lifted to the port's frame; on every component of an ``m x m``
    port)."""
    from scipy.signal import tf2ss

    a, b, c, d = _lift(*tf2ss(num, den), port.ticks)
    m = getattr(port, "channels", 1)
    if m > 1:  # the same operator on every component (inputs tick-major)
        a, b, c, d = _copies(a, b, c, d, port.ticks, m)
    return float(np.max(np.abs(np.linalg.eigvals(_coupled_matrix(port, a, b, c, d)))))


def _coupled_matrix(port, a, b, c, d):
    """State matrix of the hand port closed with ``f = -Z(q) y``.

    Parameters
    ----------
    port : analysis.passivity.HandPort
        ``x+ = A x + B f``, ``y = C x + D f`` over a frame, its inputs and
        outputs ``port.D.shape[0]`` (ticks times channels).
    a, b, c, d : numpy.ndarray
        The operator ``Z`` lifted to the same inputs and outputs (its input
        ``y``, output ``-f``; :func:`_lift`).

    Returns
    -------
    numpy.ndarray
        The closed loop's state matrix, the port's states first, then the
        operator's (``f = -(c w + d y)``, ``y = C x + D f`` solved for ``y``).
    """
    N = port.D.shape[0]
    S = np.linalg.inv(np.eye(N) + port.D @ d)
    Cy = S @ np.hstack([port.C, -port.D @ c])
    F = -(np.hstack([np.zeros((c.shape[0], port.A.shape[0])), c]) + d @ Cy)
    top = np.hstack([port.A, np.zeros((port.A.shape[0], a.shape[0]))]) + port.B @ F
    bot = np.hstack([np.zeros((a.shape[0], port.A.shape[0])), a]) + b @ Cy
    return np.vstack([top, bot])


def _copies(a, b, c, d, N, m):
    """``m`` copies of a lifted operator (``N`` inputs), one per component of
    an ``m x m`` port whose inputs and outputs are tick-major (``i m + j``)."""
    na = a.shape[0]
    A = np.kron(np.eye(m), a)
    B = np.zeros((m * na, m * N))
    C = np.zeros((m * N, m * na))
    D = np.zeros((m * N, m * N))
    for j in range(m):
        B[j * na:(j + 1) * na, j::m] = b
        C[j::m, j * na:(j + 1) * na] = c
        D[j::m, j::m] = d
    return A, B, C, D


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


#: The operator arm ranges of the literature drawn on the maps: 0.5-3 kg and
#: 100-1000 N/m (issue 13).
LITERATURE_BOX = dict(arm_mass=(0.5, 3.0), arm_stiffness=(100.0, 1000.0))




def _family(task):
    """``"rcm"`` (rotation: the lever arm maps the hand) or ``"path"``, for
    the paper's tasks and any fixture (its unit family)."""
    from models.fixtures.registry import task_family

    return task_family(task)


def _label(task):
    from models.fixtures.registry import task_label

    return task_label(task)

@dataclass(frozen=True)
class ZWidth:
    """Arm mass x arm stiffness stability maps (see the module docstring).

    Attributes
    ----------
    arm_stiffness, arm_mass : ndarray
        Axes (N/m, kg; on the cone at the hand, lever arm ``r``).
    model_stable, servo_rate_stable : ndarray of bool, shape (n_mass, n_stiffness)
    model_radius, servo_rate_radius : ndarray
    model_proved : ndarray of bool
        The model map's verdict is proved per cell
        (:attr:`analysis.gainmap.GainMap.proved`).  The servo-rate map's is
        never proved: eigenvalues of the coupled loop, with an allowance of
        ``1e-9`` above 1 for the arm's marginal modes at ``z = 1`` (its
        "stable" is "no root beyond 1 + 1e-9", which counts those modes).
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
    model_proved: np.ndarray | None = None

    def csv_text(self):
        """CSV of every cell: stiffness, mass, each map's stable flag and radius."""
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        unit = "N/m" if _family(self.task) == "path" else "N/m at the hand"
        w.writerow([f"arm_stiffness [{unit}]", "arm_mass [kg]", "model_stable",
                    "model_spectral_radius", "servo_rate_stable",
                    "servo_rate_spectral_radius", "model_proved"])
        mp = (np.zeros(self.model_stable.shape, dtype=bool) if self.model_proved is None
              else np.asarray(self.model_proved))
        for i, M in enumerate(self.arm_mass):
            for j, K in enumerate(self.arm_stiffness):
                w.writerow([repr(float(K)), repr(float(M)), int(self.model_stable[i, j]),
                            repr(float(self.model_radius[i, j])),
                            int(self.servo_rate_stable[i, j]),
                            repr(float(self.servo_rate_radius[i, j])), int(mp[i, j])])
        return buf.getvalue()

    def to_dict(self):
        """JSON-ready summary: design, axes, stable fractions, the largest
        stable arm mass per stiffness (None: none stable), the passivity verdict."""
        def limit(st):
            out = []
            for j in range(self.arm_stiffness.size):
                ok = np.nonzero(st[:, j])[0]
                out.append(None if ok.size == 0 else float(self.arm_mass[ok.max()]))
            return out

        p = self.passivity
        return {"task": self.task, "user": self.user, "k_d": self.k_d,
                "arm_damping": self.arm_damping,
                "arm_stiffness": [float(v) for v in self.arm_stiffness],
                "arm_mass": [float(v) for v in self.arm_mass],
                "model_stable_fraction": float(self.model_stable.mean()),
                "servo_rate_stable_fraction": float(self.servo_rate_stable.mean()),
                "model_largest_stable_mass": limit(self.model_stable),
                "servo_rate_largest_stable_mass": limit(self.servo_rate_stable),
                "model_not_proved": (int(self.model_stable.size) if self.model_proved is None
                                     else int(np.count_nonzero(~np.asarray(
                                         self.model_proved)))),
                "servo_rate_proved": False,
                "servo_rate_note": ("eigenvalues of the coupled loop, stable = no root "
                                    "beyond 1 + 1e-9 (the arm's marginal modes at z = 1 "
                                    "count as stable): not proved"),
                "passive": bool(p.passive), "passivity_reason": p.reason,
                "parameters": {k: (v if isinstance(v, str) or v is None else float(v))
                               for k, v in self.parameters.items()}}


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
    r2 = float(kw.get("lever_arm", 0.1)) ** 2 if _family(task) == "rcm" else 1.0
    sr = np.empty((ys.size, xs.size))
    for i, M in enumerate(ys):
        for j, K in enumerate(xs):
            sr[i, j] = couple_operator(port, *_servo_rate_arm(M, arm_damping, K, T, r2))
    # the servo-rate arm's spring and mass leave modes at z = 1 (position);
    # count a cell unstable only past rounding
    return ZWidth(task=task, user=user, k_d=float(kd), arm_damping=float(arm_damping),
                  arm_stiffness=xs, arm_mass=ys, model_stable=np.asarray(gm.stable),
                  model_radius=model_rho, servo_rate_stable=sr <= 1.0 + 1e-9,
                  servo_rate_radius=sr, passivity=pas, parameters=dict(kw, k_d=kd),
                  model_proved=np.asarray(gm.proved))


def _first_clause(text):
    """``text`` up to its first ``": "`` outside parentheses."""
    depth = 0
    for i, ch in enumerate(text):
        depth += (ch == "(") - (ch == ")")
        if ch == ":" and depth == 0 and text[i + 1:i + 2] == " ":
            return text[:i]
    return text


def z_width_box(result, box=None):
    """Is the map's ``k_d`` stable for every arm in a box (the model's arm)?

    :func:`analysis.robust.robust_stable_kd` over ``box`` (default
    :data:`LITERATURE_BOX`) at the map's design and arm damping: the
    ``k_d`` set stable for every operator of the box, certified (Edge
    Theorem, branch and bound) or not (sampled operators).

    Returns
    -------
    dict
        ``box``, ``stable_set`` (:class:`analysis.stability.StableSet`),
        ``stable`` (the map's ``k_d`` lies in it), ``certified``, ``label``
        (one line for a figure or a printout).
    """
    import warnings

    from .robust import robust_stable_kd
    from .stability import StabilityWarning

    box = dict(LITERATURE_BOX if box is None else box)
    kw = {k: v for k, v in result.parameters.items() if k not in ("k_d",) and k not in box}
    kw["arm_damping"] = result.arm_damping
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        s = robust_stable_kd(result.task, result.user, **kw, **box)
    inside = s.piece(result.k_d) is not None
    # in the tolerance band of an end the k_d is inside the set, not proved
    proved = s.proved_piece(result.k_d) is not None
    how = ("certified" if proved else "NOT certified" if not s.certified else
           f"certified set, but k_d within its tolerance {s.tolerance:g} of an end: "
           "NOT proved")
    rng = ", ".join(f"{lo:g}-{hi:g} {'kg' if k == 'arm_mass' else 'N/m'}"
                    for k, (lo, hi) in box.items())
    ivs = ", ".join(f"[{lo:.4g}, {hi:.4g})" for lo, hi in s.intervals) or "none"
    label = (f"model's arm: k_d = {result.k_d:g} "
             + ("stable for every arm in " if inside else "NOT stable for every arm in ")
             + f"{rng}\n(k_d set stable for all of them: {ivs}; {how})")
    return dict(box=box, stable_set=s, stable=bool(inside),
                certified=bool(s.certified) and (proved or not inside), label=label)


def plot_z_width(result, axes=None, *, box=None):
    """Two panels: the model's arm and the servo-rate passive arm (stable
    cells light, unstable dark, both in the legend), with the arm ranges of
    the literature (0.5-3 kg, 100-1000 N/m) and the van Beek et al. 2015 arm.

    ``box`` (a :func:`z_width_box` result) labels the dashed rectangle with
    the robust verdict for every arm in it (the model's arm)."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Rectangle

    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 6.0), sharey=True)
        fig.subplots_adjust(top=0.80, bottom=0.24, wspace=0.08)
    cmap = ListedColormap(["#b2182b", "#d1e5f0"])
    x, y = result.arm_stiffness, result.arm_mass
    p = result.passivity
    verdict = ("hand port positive real: every passive servo-rate operator stable"
               if p.passive else "hand port NOT positive real: " + _first_clause(p.reason))
    for ax, st, title in ((axes[0], result.model_stable,
                           "model's arm (position samples one tick old)"),
                          (axes[1], result.servo_rate_stable,
                           "passive arm at the servo rate (backward Euler)")):
        ax.pcolormesh(x, y, st.astype(float), cmap=cmap, vmin=0, vmax=1, shading="nearest")
        if not st.all() and st.any():
            ax.contour(x, y, st.astype(float), levels=[0.5], colors="k", linewidths=1.2)
        (m_lo, m_hi), (k_lo, k_hi) = LITERATURE_BOX["arm_mass"], LITERATURE_BOX["arm_stiffness"]
        ax.add_patch(Rectangle((k_lo, m_lo), k_hi - k_lo, m_hi - m_lo, fill=False, ls="--",
                               ec="k", lw=1.4))
        ax.plot([135.0], [0.554], "k*", ms=10)
        ax.set_xlabel("arm stiffness ("
                      f"{'N/m' if _family(result.task) == 'path' else 'N/m at the hand'})")
        ax.set_title(f"{title}\nstable {100 * st.mean():.0f} % (light), unstable dark",
                     fontsize=9)
    axes[0].set_ylabel("arm mass (kg)")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(fc="#d1e5f0", ec="0.5", label="stable"),
               Patch(fc="#b2182b", ec="0.5", label="unstable"),
               Line2D([], [], color="k", lw=1.2, label="stability boundary"),
               Line2D([], [], color="k", ls="none", marker="*", ms=10,
                      label="van Beek et al. 2015 arm (0.554 kg, 135 N/m)"),
               Patch(fill=False, ls="--", ec="k",
                     label="literature arm range" + (f";\n{box['label']}" if box else ""))]
    axes[0].figure.legend(handles=handles, loc="lower center", ncol=2, fontsize=8,
                          frameon=False, bbox_to_anchor=(0.5, 0.0))
    par = result.parameters
    ctrl = "".join(f", {label} {par[k]:g} {unit}" for k, label, unit in (
        ("force_filter_hz", "force filter", "Hz"), ("virtual_mass", "virtual mass",
                                                    "kg m^2" if _family(result.task) == "rcm" else "kg"),
        ("velocity_bandwidth_hz", "velocity loop", "Hz")) if par.get(k))
    axes[0].figure.suptitle(
        f"{_label(result.task)}/{result.user} Z-width, k_d = {result.k_d:g}, arm damping "
        f"{result.arm_damping:g} N s/m, servo delay "
        f"{par['servo_delay'] * 1e3:.3g} ms{ctrl}\n{verdict}", fontsize=9, y=0.99)
    return axes
