"""Generate ``symbolic/DERIVATION.md`` from the sympy derivation.

Every formula in the generated file is printed (``sympy.latex``) from the
expressions of :mod:`symbolic.derive` and :mod:`symbolic.paper`; the
numbers come from :mod:`symbolic.plants`.  The general forms of the
characteristic polynomial written in words are checked against sympy in
``tests/test_plants_multirate.py``.  ``tests/test_symbolic_report.py``
checks that the committed file equals the regenerated text.

Regenerate with::

    python -c "import symbolic.report as r; r.write_derivation()"
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DERIVATION_PATH", "derivation", "derivation_markdown", "write_derivation"]

#: Where the generated derivation lives (package data).
DERIVATION_PATH = Path(__file__).with_name("DERIVATION.md")


def _tex(expr):
    import sympy as sp

    from .derive import LATEX_NAMES

    names = dict(LATEX_NAMES)
    names[sp.Symbol("phi2", real=True)] = r"\varphi_2"
    return sp.latex(expr, symbol_names=names)


def _eq(expr, label=""):
    tag = rf" \qquad \text{{{label}}}" if label else ""
    return f"$$\n{expr}{tag}\n$$\n"


def _statespace_block(task, user, st, title):
    from .derive import tick_model

    m = tick_model(task, user, st, kind="closed", display=True)
    names = ", ".join(f"`{n}`" for n in m["states"])
    head = (f"**{title}** (`d={st.servo_delay_ticks}, N={st.sensor_ticks}, "
            f"L={st.latency_frames}, d_h={st.human_delay_ticks}`), state "
            f"$x = ($ {names} $)$:")
    return head + "\n\n" + _eq(
        rf"x^{{+}} = {_tex(m['A'])}\, x + {_tex(m['B'])}\, r, \qquad "
        rf"e_m = {_tex(m['C'])}\, x")


def _numbers_table():
    import numpy as np

    from models.params import paper_design

    from .plants import closed_loop, loop_gains, rotation_factors
    from .timing import structure_of

    rows = ["| task | user | k_d | s | a (1/s) | h (1/s) | T a | N T a | "
            "d, N, L, d_h | kappa_m (frame mean), kappa_h | delay-free k_d* "
            "| spectral radius |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for task in ("rcm", "path"):
        for user in ("perfect", "human"):
            kw = paper_design(task, user)
            a, h = loop_gains(task, user, c=kw["c"], c_tau=kw["c_tau"],
                              k_d=kw["k_d"], force=kw["force"],
                              human_gain=kw["human_gain"],
                              error_scale=kw["error_scale"])
            st = structure_of(servo_period=kw["servo_period"],
                              servo_delay=kw["servo_delay"],
                              sensor_period=kw["sensor_period"],
                              sensor_latency=kw["sensor_latency"],
                              human_delay=kw["human_delay"])
            T = kw["servo_period"]
            N = st.sensor_ticks
            km, kh = rotation_factors(task, user, **kw)
            free = dict(kw, servo_delay=0.0, sensor_period=T,
                        sensor_latency=0.0)
            k0 = float(rotation_factors(task, user, **free)[0][0])
            G = 2.0 / (T * kw["c"] * (1 - kw["c_tau"]) * kw["force"]
                       * kw["error_scale"] * k0)
            rho = float(np.abs(closed_loop(task, user, **kw).poles()).max())
            khs = f", {float(kh):.7f}" if user == "human" else ""
            rows.append(
                f"| {task} | {user} | {kw['k_d']:g} | {kw['error_scale']:.6g} "
                f"| {float(a):.4g} | {float(h):.4g} | {T * float(a):.4g} | "
                f"{N * T * float(a):.4g} | {st.servo_delay_ticks}, {N}, "
                f"{st.latency_frames}, {st.human_delay_ticks} | "
                f"{float(np.mean(km)):.7f}{khs} | "
                f"{G / (1 + G):.6f} | {rho:.6f} |")
    return "\n".join(rows)


def _rotating_section(w, table):
    """Section 6: the cone's rotating error frame (printed from sympy)."""
    import numpy as np
    import sympy as sp

    from models.params import paper_design

    from .derive import SYMBOLS as S, rotating_frame
    from .plants import rotation_factors

    rf = rotating_frame("rcm", "human")
    rp = rotating_frame("path", "human")
    w("## 6. Rotating error frame (cone)\n")
    w("Section 5 takes the sample, the command and the tool at the same "
      "place. On the cone the reference moves: at the reference the law's "
      "output is the twist "
      f"$v_0 = {_tex(rf.reference_velocity.T)}'$, a rotation about base $z$ "
      f"at $\\Omega = {_tex(rf.rate_value)}$, while a command waits for "
      "the sensor latency, the hold and the servo delay. The error vector of "
      "eq. (16) is measured at the tool's azimuth *at the sample*, so the "
      "correction axis is the azimuthal direction of then. "
      "`symbolic.derive.rotating_rate` writes the rate during the tick in "
      "which a command is applied about the uniformly rotating reference: "
      "tool at azimuth $\\varphi + \\Omega\\tau$, $0 \\le \\tau \\le T$, "
      "the fixture's sample taken $A_m$ ticks earlier (at "
      "$\\varphi_m = \\varphi - \\Omega T A_m$), the human's torque axis "
      "$e_\\varphi$ of $A_h$ ticks earlier. Linearised along the reference "
      "(`symbolic.derive.rotating_frame`):\n")
    w(_eq(rf"\beta_m(\tau) = {_tex(sp.factor(rf.beta_m))}, \qquad "
          rf"\beta_h(\tau) = {_tex(rf.beta_h)}, \qquad "
          rf"\beta_e(\tau) = {_tex(rf.beta_e)}"))
    w("First order is exact: a rotation about $e_3$ leaves the cone angle "
      "unchanged whatever the state, so only the input coefficients, taken "
      "along the reference, enter; the azimuth's own perturbation (the "
      "component of the correction along the cone) multiplies the input and "
      "is second order. Integrating over the application tick with the "
      "angular velocity held constant (which is what the exact rotation "
      "$\\exp(T[\\omega]_\\times)$ of the canonical simulator does), the "
      "per-tick gains $T\\beta^0$ of section 5 get the factor\n")
    w(_eq(rf"\kappa(A_m) = \frac{{1}}{{T \beta_m^0}} \int_0^T "
          rf"\beta_m(\tau)\, d\tau = {_tex(rf.kappa_m)} = "
          rf"{_tex(rf.kappa_product)}, \qquad \alpha = \Omega T"))
    w(f"and the same function of $A_h$ for the human, $\\kappa(A_h) = "
      f"{_tex(rf.kappa_h)}$. At age 0, $\\kappa(0) = "
      f"{_tex(sp.simplify(rf.kappa_m.subs(S['A_m'], 0)))}$, the exact-rotation "
      "factor of a command applied at once (left Jacobian of SO(3)). At a "
      "fixed turn $\\Delta = \\alpha A_m$, to first order in $\\alpha$:\n")
    w(_eq(rf"\kappa = {_tex(rf.kappa_series)} + O(\alpha^2) = "
          rf"\cos\left(\Delta + \frac{{\alpha}}{{2}}\right) + O(\alpha^2)"))
    w("so the turn counts to the middle of the application tick; "
      "$\\cos(\\alpha A_m)$ alone misses the half tick (0.6 % at "
      "$\\Delta = 0.35$ rad, $\\alpha = 1/30$).\n")
    w("**Ages** (from the timing of `models/simulate/`). The fixture's "
      "command formed at tick $i$ of frame $j$ from the sample "
      "$e[(j-L)N]$ is applied at tick $jN + i + d$: "
      "$A_m = d + LN + i$, $i = 0 .. N-1$; the lifted model of section 8 "
      "has these $N$ factors inside the frame (still $N$-periodic, the "
      "lifting stays exact). The human's corrective torque is "
      "$-K_h e[k-d_h]$ about $e_\\varphi$ of the tick $k$ it is formed in "
      "(the normal seen now, from the error seen $d_h$ ticks earlier; the "
      "error is the scalar cone angle, so only the axis turns): $A_h = d$. "
      "For $N = 1$ the loop stays time-invariant with $a\\,\\kappa(d+L)$ "
      "and $h\\,\\kappa(d)$.\n")
    w("Over a frame the factors telescope, "
      "$\\sum_{i<N}\\kappa(A_0 + i) = (\\sin((A_0+N)\\alpha) - "
      "\\sin(A_0\\alpha))/\\alpha = 2\\cos((A_0 + N/2)\\alpha)"
      "\\sin(N\\alpha/2)/\\alpha$: the mean turn of a frame is "
      "$\\Delta = \\alpha(d + LN + N/2)$, the one of the validation "
      "(`analysis.validate`). The straight path has no such effect: its "
      "normal does not turn, and the rate written about the moving reference "
      "(tool at arclength $\\sigma + V\\tau$, sample at "
      "$\\sigma - VTA_m$) contains none of $\\sigma, V, A_m, \\tau$: "
      f"$\\kappa = {_tex(rp.kappa_m)}$.\n")
    rows = []
    cases = [("rcm defaults, perfect", "perfect", {}),
             ("rcm defaults, human", "human", {}),
             ("2 N m, d = 10", "perfect",
              dict(force=2.0, servo_delay=10 / 300)),
             ("2 N m, d = 3, N = 4, L = 1", "perfect",
              dict(force=2.0, servo_delay=3 / 300, sensor_period=4 / 300,
                   sensor_latency=4 / 300))]
    for name, user, over in cases:
        kw = paper_design("rcm", user)
        kw.update(over)
        km, kh = rotation_factors("rcm", user, **kw)
        T = kw["servo_period"]
        d = round(kw["servo_delay"] / T)
        N = round(kw["sensor_period"] / T)
        L = round(kw["sensor_latency"] / kw["sensor_period"])
        alpha = kw["c"] * kw["force"] * T
        ages = f"{d + L * N}" if N == 1 else f"{d + L * N} .. {d + L * N + N - 1}"
        kmean = float(np.mean(km))
        khs = f"{float(kh):.7f}" if user == "human" else "-"
        rows.append(f"| {name} | {alpha:.6g} | {ages} | {kmean:.7f} | {khs} "
                    f"| {1.0 / kmean - 1.0:.3g} |")
    table("| case | $\\alpha$ (rad) | $A_m$ | $\\kappa_m$ (mean over the frame) "
          "| $\\kappa_h$ | $1/\\kappa_m - 1$ |\n|---|---|---|---|---|---|", rows)
    w("For the perfect user with $N = 1$ the stability boundary in the loop "
      "gain $a$ is exactly $1/\\kappa_m$ times that of the old "
      "(non-rotating) model, so $1/\\kappa_m - 1$ is by how much the old "
      "model underestimated it; for $N > 1$ the frame mean is an "
      "approximation. Checked in `tests/test_symbolic_rotating_frame.py` "
      "against finite differences of the exact-rotation tick of "
      "`models.fixture_velocity` at random ages, and against the canonical "
      "simulator (per-tick gains regressed on the simulated error, and the "
      "decay rate of an AR fit against the plant's dominant pole), both to "
      "relative 1e-6.\n")


def _controller_section(w):
    """Section 13: the controller's own dynamics (issue 13)."""
    import sympy as sp

    from .derive import SYMBOLS as S
    from .derive_controller import controller_dynamics, delay_free_polynomials

    cd = controller_dynamics("path")
    cr = controller_dynamics("rcm")
    w("## 13. The controller's own dynamics\n")
    w("Three elements, each off by default (the model of sections 7-9, "
      "bitwise): `force_filter_hz` $f_c$, `virtual_mass` $m_v$, "
      "`velocity_bandwidth_hz` $f_v$ (keywords of `symbolic.plant_arrays`, "
      "`closed_loop`, `fixture_loop`, `characteristic_coefficients`, every "
      "analysis and `models.simulate.simulate`; derived in "
      "`symbolic/derive_controller.py`, assembled in `symbolic/controller.py`, "
      "simulated in `models/controller.py`).\n")
    w("**Discretisation.** A first-order lag $\\tau \\dot y + y = u$ with "
      "$u$ held over a tick, solved by `sympy.dsolve`: "
      "$y[k] = y[k-1] + \\beta (u[k] - y[k-1])$ with\n")
    w(_eq(rf"\beta = {_tex(cd.lag_gain)}, \qquad \beta_f = "
          rf"{_tex(cd.force_filter_gain)}, \qquad \alpha_v = "
          rf"{_tex(cd.velocity_loop_gain)}"))
    w("for the force filter ($\\tau = 1/(2\\pi f_c)$) and the velocity loop "
      "($\\tau = 1/(2\\pi f_v)$, the convention of "
      "`models.robot.Robot.velocity_lag`).\n")
    w("**Virtual mass.** $m_v \\dot v + v/c_{dir} = f$ along each direction "
      "of eq. (8): $\\dot v = (m_v Y)^{-1}(Y f - v)$, $Y = c([D_g] + c_\\tau "
      "\\langle D_g \\rangle)$. $[D_g]$ and $\\langle D_g \\rangle$ are "
      "complementary projectors (checked in sympy: $(m_v Y)^{-1} = "
      "[D_g]/(m_v c) + \\langle D_g\\rangle/(m_v c c_\\tau)$), so with $f$ "
      "and $D_g$ held $v[k] = \\Phi v[k-1] + (I - \\Phi) Y f[k]$, "
      "$\\Phi = e^{-T/(m_v c)} [D_g] + e^{-T/(m_v c c_\\tau)} \\langle D_g "
      "\\rangle$. Linearised about the reference in the 6-D coordinates "
      "(the $D_g(e_m)$ of eq. (11), previous velocity $v_0 + v_n n$):\n")
    w(_eq(rf"\frac{{\partial v_n[k]}}{{\partial v_n[k-1]}} = "
          rf"{_tex(cd.mass_previous)}, \qquad "
          rf"\frac{{\partial v_n[k]/\partial e_m}}{{\beta_m}} = "
          rf"\frac{{\partial v_n[k]/\partial f_h}}{{\beta_h}} = "
          rf"{_tex(cd.mass_input['e_m'])}"))
    same = all(sp.simplify(cr.mass_input[k] - cd.mass_input[k]) == 0
               for k in ("e_m", "f_h"))
    w("on the path and the same on the cone "
      f"(`{same}`): the normal velocity relaxes to the massless law's "
      f"$v^*_n$ with time constant ${_tex(cd.mass_time_constant)}$ "
      "($\\beta_m' = 1 - e^{-T/(m_v c c_\\tau)}$; instantaneous for "
      "$c_\\tau = 0$, where the normal is locked).\n")
    w("**Frames.** The force filter runs on the sensor's readings, which turn "
      "with the tool: on the cone in the frame turned by the tool's azimuth "
      "about the cone axis (there the push about the axis is a constant and "
      "the corrective torque about $e_\\varphi$ a scalar); the rendered "
      "velocity of the virtual mass is kept in the same frame. The velocity "
      "loop acts on base-frame twists (as the simulator's lag). In the frame "
      "turning with the reference (a complex number per horizontal vector, "
      "age $A$ giving $e^{jA\\alpha}$) the rate a twist $\\xi$ adds to the "
      "cone angle over a tick is $\\mathrm{Re}(K_0 \\xi)$, "
      "$K_0 = (e^{j\\alpha} - 1)/(j\\alpha)$, and $\\kappa(A) = "
      "\\mathrm{Re}(K_0 e^{jA\\alpha})$ (sympy: "
      f"`{cd.kappa_projection}`). Lags in the turning frame have real "
      "coefficients and commute with $\\mathrm{Re}$: scalar lags on the "
      "$\\kappa$-weighted terms. A base-frame lag turns by $e^{j\\alpha}$ per "
      "tick in that frame, $\\xi[k] = (1-\\alpha_v) e^{j\\alpha} \\xi[k-1] + "
      "\\alpha_v e^{jd\\alpha} \\mu[k-d]$: with the velocity loop on the cone "
      "the commands carry the phases $e^{j(LN+i)\\alpha}$ (fixture) and 1 "
      "(operator) instead of $\\kappa$, the virtual-mass state, the servo "
      "delay line and the lag are 2-D (real and imaginary parts), and "
      "$e[k+1] = e[k] + T\\,\\mathrm{Re}(K_0 \\xi[k])$. The path has "
      "$\\alpha = 0$ (scalar states).\n")
    w("**Tick model** (each element the identity when off):\n")
    w(_eq(r"y[k] = y[k-1] + \beta_f (f_h[k] - y[k-1]),\quad "
          r"v^*[k] = \kappa_m(i) \beta_m x_j + \kappa_h \beta_h y[k],\quad "
          r"\mu[k] = \mu[k-1] + \beta_m' (v^*[k] - \mu[k-1]),\quad "
          r"w[k] = w[k-1] + \alpha_v (\mu[k-d] - w[k-1]),\quad "
          r"e[k+1] = e[k] + T w[k]"))
    w("with $f_h = -K_h e[k-d_h] - (c_0 e[k] + c_1 e[k-1] + c_2 e[k-2])$ (the "
      "operator's force and the arm's, both filtered; the nominal push is a "
      "constant). New states after the tick states: `f_filt`, `v_m`, `w` "
      "(cone with the velocity loop: `v_m.re`, `v_m.im`, `w.re`, `w.im`, "
      "`v.im[k-1..k-d]`). The fixture still enters only through $x$: the loop "
      "stays affine and of rank one in $g$. For $N = 1$ each lag multiplies "
      "the characteristic polynomial by its factor and its input terms by "
      "$\\beta z$: $(z-1) z^{d+m} \\prod (z - 1 + \\beta_i)$ plus "
      "$T a\\kappa z^{m-L}$ times the factors of the lags on the fixture's "
      "path ($\\mu$, $w$) and $T h \\kappa_h z^{m-d_h}$ (and the arm's "
      "terms) times those on the operator's (also $y$). Delay-free "
      "($d = L = d_h = 0$, $N = 1$), $\\beta$ the element's gain, from "
      "$\\det(zI - A)$ of the sympy tick matrices:\n")
    polys = delay_free_polynomials()
    z = S["z"]
    for key, label in (("force_filter", "force filter, operator"),
                       ("virtual_mass", "virtual mass (or velocity loop), "
                        "perfect user"),
                       ("velocity_loop_cone", "velocity loop on the cone, "
                        "perfect user")):
        e = polys[key].as_expr()
        if key == "velocity_loop_cone":
            e = sp.collect(sp.expand(e), z, sp.factor)
        else:
            e = sp.collect(sp.expand(e), z, sp.factor)
        w(f"- {label}:\n")
        w(_eq(rf"p(z) = {_tex(e)}"))
    w("Tested in `tests/test_controller_dynamics.py` against these closed "
      "forms, and against the simulator with the same dynamics (canonical "
      "straight path and exact-rotation cone with the arm of van Beek et al. "
      "2015: stability boundaries within 1 % in $g$).\n")


def derivation(fixture, user="perfect", *, numbers=True, **design):
    """The readable derivation of any fixture (markdown).

    :func:`symbolic.fixture_report.derivation` (its docstring); this
    module's :func:`derivation_markdown` stays the paper's two tasks.
    """
    from .fixture_report import derivation as _derivation

    return _derivation(fixture, user, numbers=numbers, **design)


def derivation_markdown():
    """The text of ``DERIVATION.md``, generated from the sympy derivation.

    Returns
    -------
    str
        Markdown with LaTeX (``$$ ... $$``) formulas.
    """
    import sympy as sp

    from . import paper
    from .derive import (
        SYMBOLS as S,
        characteristic_polynomial,
        linearise,
        normal_velocity,
    )
    from .timing import Structure

    z = S["z"]
    out = []

    def w(text):
        """Append one markdown block (blocks are separated by a blank line)."""
        out.append(text.strip("\n") + "\n\n")

    def table(header, rows):
        w("\n".join([header] + rows))
    w("# Derivation of the linearised fixture loop\n")
    w("<!-- generated by symbolic.report.write_derivation(); do not edit. "
      "tests/test_symbolic_report.py checks that this file equals the "
      "regenerated text. -->\n")
    w(f"Generated from the sympy expressions of `symbolic/derive.py` "
      f"(sympy {sp.__version__}). Every formula below is printed by sympy "
      "from the derivation; none is typed in. Equation numbers refer to "
      "Marayong et al., *Spatial Motion Constraints*.\n")

    # 1. symbols
    w("## 1. Symbols and assumptions\n")
    w("| symbol | meaning | unit | sympy assumption |\n|---|---|---|---|\n"
      "| $c$ | admittance gain | m/(N s); rad/(N m s) for the cone | positive |\n"
      "| $c_\\tau$ | non-preferred compliance ratio, in $[0, 1]$ | - | nonnegative |\n"
      "| $k_d$ | closed-loop gain of eq. (11), in $[0, 1)$ | - | nonnegative |\n"
      "| $F$ | nominal user force along $D$ (torque about the cone axis) | N (N m) | positive |\n"
      "| $T$ | servo period | s | positive |\n"
      "| $s$ | error scale: measured-error unit per m (per rad) | px/m, ... | positive |\n"
      "| $K_h$ | human corrective gain | N/m (N m/rad) | nonnegative |\n"
      "| $e$ | true error: signed normal offset (path), cone-angle deviation (cone) | m (rad) | real |\n"
      "| $e_m$ | held measured error, $s\\,e[(\\lfloor k/N\\rfloor - L)N]$ | error unit | real |\n"
      "| $f_h$ | human corrective force (torque), $-K_h e[k-d_h]$ | N (N m) | real |\n"
      "| $d, N, L, d_h$ | servo delay (ticks), ticks per frame, latency (frames), human delay (ticks) | - | integers |\n"
      "| $\\Omega$, $\\alpha$ | cone: reference rate about base $z$; its turn per tick $\\alpha = \\Omega T$ | rad/s, rad | real, positive |\n"
      "| $\\tau$ | time into the tick in which a command is applied | s | nonnegative |\n"
      "| $A_m, A_h$, $\\kappa(A)$ | age (ticks from sample to application) of the fixture's and the human's command; rotation factor of that age | - | integers |\n")

    # 2. the law
    w("## 2. The control law\n")
    w(_eq(r"v = c\left([D_g] + c_\tau \langle D_g \rangle\right) f", "(8)"))
    w(_eq(r"D_g = (1 - k_d)[D]f + k_d \lVert f \rVert \langle D \rangle u, "
          r"\quad [D] = D(D'D)^{+}D', \ \langle D \rangle = I - [D]",
          "(11), (4), (5)"))
    w("written in sympy in the paper's 6-D wrench/twist coordinates "
      "(`symbolic.derive._fixture_velocity`).\n")

    # 3. geometry
    from models.params import paper_design
    from models.tasks import SinePath

    _pd = paper_design("path", "perfect")
    _sp = SinePath()
    crest_kappa = _sp.amplitude * _sp.wavenumber ** 2
    _N = round(_pd["sensor_period"] / _pd["servo_period"])
    _age = (_pd["servo_delay"] / _pd["servo_period"]
            + _pd["sensor_latency"] / _pd["servo_period"] + _N / 2)
    crest_turn = crest_kappa * _pd["c"] * _pd["force"] * _pd["servo_period"] * _age
    # 3. geometry
    w("## 3. Task geometry and users\n")
    w("**Path** (section V): a straight reference line with generic tangent "
      "angle $\\psi$, $t = (\\cos\\psi, \\sin\\psi, 0)$, "
      "$n = (-\\sin\\psi, \\cos\\psi, 0)$; $D = [t; 0]$ (eq. 17); the tool "
      "is $e$ along $n$ from its closest point; $u = s(\\text{closest} - "
      "\\text{tool}) = -e_m n$ from the held sample; the error rate is "
      "$\\dot e = n \\cdot v$ (exact also for a curved path: the gradient of "
      "the distance to a curve is the normal at the closest point).  On a "
      "curved path the delays matter at first order, not at order $T^2$: "
      "between the camera sample (which gives $D$, $n$ and $e_m$) and the "
      "tick in which its command is applied, the closest point moves on by "
      "the speed $V = cF$ times the age, so the normal turns by "
      "$\\Delta = V T (A + 1/2) / R$, $A = d + LN + i$, $R$ the radius of "
      "curvature (curvature x speed x loop delay; "
      f"{crest_turn:.3f} rad on the mean age at the sine's crests, "
      f"$R$ = {1e3 / crest_kappa:.2f} mm, at the path defaults).  "
      "It is the mechanism of the cone's rotation factor (section 6).  The "
      "straight reference of this derivation leaves it out; "
      "`analysis.curvature` linearises the law on a circle (frozen curvature) "
      "and `paper_figs/README.md` gives its effect on the path's boundary.\n")
    w("**RCM cone** (section IV): tool axis $z$ at cone angle $\\gamma + e$, "
      "azimuth $\\varphi$; $n$ the closest cone direction (same azimuth, "
      "angle $\\gamma$, see section 11); $D = [0\\,0\\,0\\,0\\,0\\,1]'$ "
      "(eq. 12); $u = s[0; z_m \\times n]$ (eq. 16) with $z_m$ the held "
      "measured axis, $e_m = s\\,\\delta_m$; $\\dot z = \\omega \\times z$ and "
      "$\\dot e = -\\dot z_3 / \\sin(\\gamma + e)$.\n")
    w("**Users**: perfect, $f = F\\,t$ (path) or $F e_3$ (cone), the "
      "paper's autonomous mode; human, in addition $f_h$ along $n$ (path) or "
      "along $e_\\varphi = e_3 \\times z / \\lvert e_3 \\times z \\rvert$ (cone, "
      "the axis whose rotation increases the cone angle), "
      "$f_h[k] = -K_h e[k - d_h]$ on the true error.\n")
    w("**Robot**: velocity-controlled, the command computed at tick $k$ is "
      "applied at tick $k + d$: $e[k+1] = e[k] + T v_n[k-d]$.\n")

    # 4. nonlinear rate
    w("## 4. Nonlinear error rate (perfect user)\n")
    # the laws are invariant to rotating the path in its plane (psi) and
    # the tool about the cone axis (phi): print them at psi = phi = 0
    # (tests/test_symbolic_report.py checks the invariance numerically)
    vp = sp.factor(sp.cancel(normal_velocity("path", "perfect")
                             .subs(S["psi"], 0)))
    vr = sp.factor(sp.cancel(sp.trigsimp(normal_velocity("rcm", "perfect")
                                         .subs(S["phi"], 0))))
    w("At $\\psi = 0$ and $\\varphi = 0$ (the law is invariant to rotating "
      "the path in its plane and the tool about the cone axis; section 5 "
      "keeps $\\psi, \\varphi$ generic), simplified by sympy:")
    w(_eq(rf"\dot e_\text{{path}} = {_tex(vp)}"))
    w(_eq(rf"\dot e_\text{{cone}} = {_tex(vr)}"))
    w("The cone rate does not depend on the true error $e$ (only on the "
      "measured $e_m$): $e$ cancels. The correction saturates: on the path "
      "its magnitude peaks at $k_d |e_m| = 1 - k_d$, so the linear model "
      "holds for $|e_m| \\ll (1 - k_d)/k_d$ error units.")

    # 5. linearisation
    w("## 5. Linearisation about the reference\n")
    w("Differentiating the rate at $e = e_m = f_h = 0$:\n")
    w(_eq(r"v_n = \beta_e e + \beta_m e_m + \beta_h f_h + O(2), \qquad "
          r"a = -s \beta_m, \quad h = K_h \beta_h"))
    rows = []
    for task in ("path", "rcm"):
        for user in ("perfect", "human"):
            lin = linearise(task, user)
            rows.append(
                f"| {task} | {user} | ${_tex(lin.rate_at_reference)}$ | "
                f"${_tex(lin.beta_e)}$ | ${_tex(sp.factor(lin.beta_m))}$ | "
                f"${_tex(lin.beta_h)}$ | ${_tex(sp.factor(lin.loop_gain))}$ | "
                f"${_tex(lin.human_gain)}$ |")
    table("| task | user | $v_n(0)$ | $\\beta_e$ | $\\beta_m$ | $\\beta_h$ | "
          "$a$ (1/s) | $h$ (1/s) |\n|---|---|---|---|---|---|---|---|", rows)
    w("About a reference at rest (section 6 adds the cone's rotating "
      "error frame) both tasks give the same linear law: with "
      "$g = k_d/(1-k_d)$, "
      "$v_n[k] = -c(1-c_\\tau)F g\\, e_m[k] - c c_\\tau K_h e[k-d_h]$, the "
      "fixture loop gain $a = c(1-c_\\tau) F s g$ and the human loop gain "
      "$h = c c_\\tau K_h$. $c_\\tau = 1$ removes the fixture loop "
      "($a = 0$), $c_\\tau = 0$ the human loop.\n")

    # 6. rotating error frame
    _rotating_section(w, table)

    # 7. tick model
    w("## 7. Tick model with shift registers\n")
    w("With the fixture input $x = e_m - r$ (the closed-loop input $r$ is a "
      "reference offset in error units) held over a frame:\n")
    w(_eq(r"v[k] = \beta_e e[k] + \beta_m x_j + \beta_h f_h[k], \quad "
          r"e[k+1] = e[k] + T\, v[k-d], \quad e_m = s\, e[(j-L)N]"))
    w("Each delay is a chain of shift-register states: "
      "`v[k-1] .. v[k-d]` (servo), `e[k-1] .. e[k-m]` (human, and the "
      "sensor when $N = 1$ or $LN \\le d_h$; $m = \\max(d_h, LN)$ then, else "
      "$m = d_h$) and `e[(j-1)N] .. e[(j-L)N]` (frame samples otherwise). "
      "Matrices by `symbolic.derive.tick_model` (Jacobian of the composed "
      "update equations), in the loop gains:\n")
    w(_statespace_block("path", "human", Structure(1, 1, 1, 2),
                        "Human user, tick rate"))
    w(_statespace_block("path", "perfect", Structure(1, 3, 1, 0),
                        "Perfect user, lifted over N = 3 ticks"))
    w("The cone's matrices are the same with the rotation factors of "
      "section 6 on the input terms:\n")
    w(_statespace_block("rcm", "human", Structure(1, 1, 1, 2),
                        "Cone, human user, tick rate"))
    w(_statespace_block("rcm", "perfect", Structure(1, 3, 1, 0),
                        "Cone, perfect user, lifted over N = 3 ticks"))
    w("**Operator arm impedance (optional keywords `arm_mass`, "
      "`arm_damping`, `arm_stiffness`, `lever_arm`).** The passive arm "
      "pushes back along the error direction with the simulator's backward "
      "differences of the true error, through the same admittance "
      "coefficient $\\beta_h$ as the operator's corrective force (and, on "
      "the cone, the same factor $\\kappa(d)$):\n")
    w(_eq(r"f_a[k] = -r^2\Big(\frac{M}{T^2}(e[k] - 2e[k-1] + e[k-2]) "
          r"+ \frac{B}{T}(e[k] - e[k-1]) + K e[k]\Big) "
          r"= -(c_0 e[k] + c_1 e[k-1] + c_2 e[k-2])"))
    w("with $r$ the lever arm on the cone (1 on the path). It adds "
      "$-\\beta_h \\kappa(d)\\, c_i$ to the velocity row at `e`, `e[k-1]`, "
      "`e[k-2]` (the error line keeps at least two states), and, at "
      "$N = 1$, $T \\beta_h \\kappa(d)(c_0 z^m + c_1 z^{m-1} + c_2 z^{m-2})$ "
      "to the characteristic polynomial of section 9. It does not depend on "
      "$k_d$, so the loop stays affine in $g$. At $k_d = 0$ it is a loop of "
      "its own, with radius 1.789 on the cone's defaults "
      "(`analysis.full_model.arm_admittance_radius`).\n")
    w("**Which operator the certificates cover.** With the hand velocity over "
      "tick $k$, $y[k] = (e[k+1] - e[k])/T$, the arm above is "
      r"$f_a[k] = -\big(\frac{M}{T}(y[k-1] - y[k-2]) + B\, y[k-1] + K e[k]\big)$: "
      "the backward-Euler impedance one tick late (timing `\"tick\"`, the "
      "default of the simulator and the only arm of `symbolic.plant_arrays`). "
      "The simulator also has the operator acting on the current tick's motion "
      "(`models.operators`, timing `\"servo\"`):\n")
    w(_eq(r"f_a[k] = -\Big(\frac{M}{T}(y[k] - y[k-1]) + B\, y[k] + K e[k+1]\Big), "
          r"\qquad Z(z) = \frac{M (1 - z^{-1})}{T} + B + \frac{K T}{1 - z^{-1}}"))
    w("positive real for $M, B, K \\ge 0$ ($s = (1 - z^{-1})/T$ maps "
      "$|z| \\ge 1$ into $\\mathrm{Re}\\, s \\ge 0$), and any linear impedance "
      "$Z(z)$ from $y$ to the force (`models.operators.Impedance`); with no servo "
      "delay $y[k]$ depends on $f[k]$ and the simulator solves for it each tick. "
      "The box results (`analysis.stable_kd_intervals` with ranges, the Edge "
      "Theorem) cover the tick-timing arm with constant parameters anywhere in "
      "the box (not parameters that vary in time: measured, not proved, in "
      "`analysis.operator_validation`). The passivity results (`analysis.passivity`) "
      "cover every linear time-invariant servo-timing operator that is positive "
      "real at the servo rate; the tick-timing arm is strictly proper (not "
      "positive real) and is not covered by them. The linear counterpart of a "
      "servo-timing operator is the hand port closed with it "
      "(`analysis.operator_validation.coupled_radius`: no servo delay, $K_h$ "
      "removed) or the tick loop with it "
      "(`analysis.operator_validation.servo_operator_plant`: a servo delay of at "
      "least one tick, $y[k] = v[k-d]$, $K_h$ kept), not `plant_arrays`. The two "
      "timings differ: at the paper's one-tick servo delay, camera every tick, "
      "1 kg, 50 N s/m, 100 N/m is stable for $k_d < 0.657$ with the tick timing "
      "and for $k_d < 0.5122$ with the servo timing (van Beek's arm: 0.6263 and "
      "0.6103), and the 1.5 kg vertices of the "
      "box 0.5-1.5 kg x 2-50 N s/m x 100-1000 N/m, certified for "
      "$k_d < 0.6221$ with the tick timing, are unstable at every $k_d$ with the "
      "servo timing (`tests/test_operators.py`).\n")

    # 8. lifting
    w("## 8. Lifting to the frame rate\n")
    w("With $N > 1$ the tick model is $N$-periodic (the input is held for "
      "$N$ ticks). Writing one tick as $\\xi^{+} = M \\xi + b\\, x$ for the "
      "tick-rate states $\\xi$, one frame is\n")
    w(_eq(r"\xi_{j+1} = M^N \xi_j + \Big(\sum_{i=0}^{N-1} M^i b\Big) x_j, "
          r"\qquad \begin{pmatrix} M & b \\ 0 & 1 \end{pmatrix}^N = "
          r"\begin{pmatrix} M^N & \sum_{i<N} M^i b \\ 0 & 1 \end{pmatrix}"))
    w("On the cone tick $i$ of the frame adds $\\kappa(d + LN + i)\\, b\\, x_j$ "
      "(section 6), so the frame's input column is "
      "$\\sum_{i<N} \\kappa(d+LN+i) M^{N-1-i} b$ (Horner's rule over the "
      "ticks); the model stays $N$-periodic at the tick rate and exact at "
      "the frame rate.\n")
    w("and the frame-sample register shifts in $e[jN]$. Closing "
      "$x_j = s\\, e[(j-L)N] - r_j$ gives a single-rate system at "
      "$dt = NT$ whose state is the tick state at the frame start: exact, "
      "no approximation (checked against a tick-level simulation over 300 "
      "frames to 1e-10).\n")

    # 9. characteristic polynomials
    w("## 9. Characteristic polynomials\n")
    w("General form at the tick rate ($N = 1$, $m = \\max(L, d_h)$, "
      "$h = 0$ and $d_h = 0$ for the perfect user; $\\kappa \\equiv 1$ for "
      "the path):\n")
    w(_eq(r"p(z) = z^{d+m}(z-1) + T a\,\kappa(d+L)\, z^{m-L} "
          r"+ T h\,\kappa(d)\, z^{m-d_h}"))
    w("Lifted perfect user ($N > 1$, $d = qN + \\rho$, $0 \\le \\rho < N$), "
      "times $z$ to the number of remaining (deadbeat) states:\n")
    w(_eq(r"p(z) = z^{q+L+1}(z-1) + T a\big(K_1 z + K_2\big), \quad "
          r"K_1 = \sum_{i=0}^{N-\rho-1} \kappa(d+LN+i), \ "
          r"K_2 = \sum_{i=N-\rho}^{N-1} \kappa(d+LN+i) "
          r"\quad (\text{divided by } z \text{ when } \rho = 0)"))
    w("For the path $K_1 = N - \\rho$, $K_2 = \\rho$. Both forms are "
      "checked against sympy's `charpoly` in the tests. Examples from sympy "
      "(the cone's differ from the path's by the rotation factors):\n")
    rows = []
    cases = [("perfect", Structure(0, 1, 0, 0)),
             ("perfect", Structure(1, 1, 0, 0)),
             ("perfect", Structure(1, 1, 1, 0)),
             ("perfect", Structure(1, 10, 1, 0)),
             ("human", Structure(0, 1, 0, 0)),
             ("human", Structure(1, 1, 0, 3)),
             ("human", Structure(1, 2, 1, 2))]
    for task in ("rcm", "path"):
        for user, st in cases:
            p = characteristic_polynomial(task, user, st).as_expr()
            rows.append(
                f"| {task} | {user} | {st.servo_delay_ticks}, "
                f"{st.sensor_ticks}, {st.latency_frames}, "
                f"{st.human_delay_ticks} | "
                f"${_tex(sp.collect(sp.expand(p), z))}$ |")
    table("| task | user | d, N, L, d_h | $\\det(zI - A)$ |\n|---|---|---|---|",
          rows)
    w("The paper's designs have $d = 1$, and for the path $N = 10$, "
      "$L = 1$ and $d_h = 45$ (0.15 s): order $1 + d + \\max(d_h, LN) = 47$ "
      "for the human at the frame rate.\n")

    # 10. loop gain
    w("## 10. How the loop gain depends on the parameters\n")
    w(_eq(r"a = c\,(1 - c_\tau)\, F\, s\, \frac{k_d}{1 - k_d}, \qquad "
          r"T a = \text{per-tick gain}, \qquad N T a = \text{per-frame gain}"))
    w("The fixture's correction is proportional to the force $F$ (through "
      "$\\lVert f \\rVert$ in eq. 11 and the admittance $c$), to "
      "$1 - c_\\tau$ (the compliance it acts through), to $g = k_d/(1-k_d)$ "
      "and to the error unit $s$: eq. (11) adds $k_d \\lVert f \\rVert "
      "\\langle D \\rangle u$ (force times error unit) to $(1-k_d)[D]f$ "
      "(force). With the path error in camera pixels, "
      "$s = 1/\\sqrt{0.002\\,\\mathrm{mm}^2} = 22360.68$ px/m, the same "
      "$k_d$ gives a loop gain 22360.68 times that of the error in metres. "
      "Without delays and with $N = 1$, $e[k+1] = (1 - T a \\kappa(0)) e[k]$ "
      "is stable iff $T a \\kappa(0) < 2$ ($\\kappa(0) = 1$ for the path, "
      "$\\sin\\alpha/\\alpha$ for the cone), i.e.\n")
    w(_eq(r"k_d < k_d^* = \frac{G}{1 + G}, \qquad "
          r"G = \frac{2}{T c (1 - c_\tau) F s\, \kappa(0)}"))
    w("Numbers at the documented defaults (`models.params.paper_design`; "
      "spectral radius of `closed_loop`, the lifted model for the path):\n")
    w(_numbers_table())
    w("The delay-free bound is an upper bound only; the exact stable sets "
      "with the delays and the sampling are the analysis package's job.\n")

    # 11. paper statements
    w("## 11. Statements of the paper verified with sympy\n")
    R = paper.eq15_matrix()
    w("**Eq. (15)** is the transpose of $R_x(\\theta_1) R_y(\\theta_2)$: "
      "sympy simplifies $R_{xyz} - (R_x R_y)'$ to "
      f"${_tex(paper.eq15_residual())}$, with\n")
    w(_eq(rf"R_{{xyz}} = {_tex(R)}"))
    w("So with the tool orientation $R = R_x(\\theta_1)R_y(\\theta_2)$ "
      "(tool to base), $R_{xyz} = R'$ maps base-frame vectors to tool "
      "coordinates, and eq. (13) is the base $z$ axis in the tool frame.\n")
    d1, d2 = paper.closest_cone_azimuth()
    r16 = paper.eq16_residual()
    w("**Eq. (16)**: the closest cone direction to $z$ has the same azimuth "
      f"($\\partial_{{\\varphi_2}}(z \\cdot n) = {_tex(d1)}$ and "
      f"$\\partial^2_{{\\varphi_2}}(z \\cdot n) = {_tex(d2)} < 0$ at "
      "$\\varphi_2 = \\varphi$); then $[D]u = D(D'u)$ with "
      f"$D'u = {_tex(r16['base'])}$ in the base frame and "
      f"${_tex(r16['tool'])}$ in the tool frame, so the paper's condition "
      "$[D]u = 0$ holds. For a cone direction at another azimuth "
      f"$\\varphi_2$: $D'u = {_tex(r16['other_azimuth'])} \\ne 0$.\n")
    sub = paper.subspace_residuals()
    ok = all(m.is_zero_matrix for m in sub.values())
    w("**Section III remark** (eq. 8 with eq. 10 is a pure subspace "
      "constraint): for a generic direction $g = D_c$, "
      "$\\langle g \\rangle v = 0$ and $[g] v = v$ when $c_\\tau = 0$, "
      "$[\\lambda g] = [g]$ (so eqs. 9 and 10 give the same law), and on "
      "the path $v \\times D_c = 0$ with eq. (10) written out: all residuals "
      f"simplify to zero (`{ok}`).\n")

    # 12. modelling notes
    w("## 12. What the linear model leaves out\n")
    w("- Path curvature: the normal's turn between sample and application "
      "(section 3; first order in the delays), the offset it forces and the "
      "saturation of section 4 at that offset (`analysis.curvature`, the "
      "frozen-curvature model, quantifies the effect on the boundary).\n"
      "- The joint-rate hold of the simulator's default RCM integration "
      "(forward Euler in joint space); the model follows the exact rotation "
      "$\\exp(T[\\omega]_\\times)$ of the canonical simulator (section 6).\n"
      "- The displayed error and azimuth of the non-canonical human "
      "(`HumanModel.sees = \"display\"`), the operator's push variation, "
      "noise and quantisation (simulator options); the "
      "arm impedance is in the model only when its keywords are given "
      "(section 7), the force filter, virtual mass and velocity loop when "
      "theirs are (section 13).\n"
      "- How much each of these moves the stability boundary of the full "
      "simulator is measured by twin runs in `paper_figs/README.md` "
      "(`analysis.validate.validate_boundaries(model=\"full\")`).\n")

    # 13. controller dynamics
    _controller_section(w)
    return "".join(out)


def write_derivation(path=None):
    """Write :func:`derivation_markdown` atomically (a temporary file beside
    the target, mode 0644, then ``os.replace``; symbolic.cache's writer).

    Parameters
    ----------
    path : str or Path, optional
        Target file; default :data:`DERIVATION_PATH`.

    Returns
    -------
    Path
        The file written.
    """
    from .cache import _write_text

    path = Path(DERIVATION_PATH if path is None else path)
    _write_text(path, derivation_markdown())
    return path
