r"""The admittance controller's own dynamics in the linear tick model.

Three elements (issue 13), each off by default (the model is then the one of
:func:`symbolic.plants._assemble`, bitwise):

``force_filter_hz`` (``f_c``, Hz; None = off)
    first-order low-pass on the sensed force, exact zero-order-hold
    discretisation ``y[k] = y[k-1] + beta_f (f[k] - y[k-1])``,
    ``beta_f = 1 - exp(-2 pi f_c T)``.  It acts on the tool-frame readings:
    on the cone in the frame that turns with the tool's azimuth (in which the
    push along the cone axis is constant and the corrective torque about the
    azimuthal direction is a scalar), on the path in the base frame.  Only the
    force perturbations (the operator's corrective force and the arm's force)
    pass through it; the nominal push is a constant.
``virtual_mass`` (``m_v``, kg on the path, kg m^2 on the cone; 0 = off)
    the admittance becomes ``m_v dv/dt + v / c_dir = f`` along each direction
    of eq. (8); with the force held over a tick its exact update is
    ``v[k] = Phi v[k-1] + (I - Phi) Y(D_g) f[k]``, ``Phi = exp(-T/(m_v c))
    [D_g] + exp(-T/(m_v c c_tau)) <D_g>``.  Linearised about the reference
    (:func:`symbolic.derive.controller_dynamics`) the normal velocity obeys
    ``v_n[k] = v_n[k-1] + beta_m (v*_n[k] - v_n[k-1])`` with ``v*_n`` the
    massless law's and ``beta_m = 1 - exp(-T/(m_v c c_tau))`` (1 when
    ``c_tau = 0``).  Its state is kept in the same turning frame as the
    filter (on the cone the rendered velocity is stored in the tool's
    azimuthal frame).
``velocity_bandwidth_hz`` (``f_v``, Hz; None = ideal)
    the robot's velocity loop, a first-order lag from the delayed command to
    the motion, ``w[k] = w[k-1] + alpha_v (v[k-d] - w[k-1])``,
    ``alpha_v = 1 - exp(-2 pi f_v T)`` (time constant ``1/(2 pi f_v)``, the
    convention of ``models.robot.Robot.velocity_lag``).  It acts on
    base-frame twists (as the simulator's lag does).

Frames on the cone
------------------
In the frame that turns with the reference (a complex number per
horizontal vector, age ``A`` ticks giving the phase ``e^{j A alpha}``,
``alpha = c F T``), the rate that a twist ``xi`` applied over a tick adds to
the cone angle is ``Re(K_0 xi)``, ``K_0 = (e^{j alpha} - 1)/(j alpha)``,
which gives the factors ``kappa(A) = Re(K_0 e^{j A alpha})`` of
:func:`symbolic.plants.rotation_factors`.  Lags in the turning frame have
real coefficients and commute with ``Re``: they are scalar lags on the
``kappa``-weighted terms.  A base-frame lag turns by ``e^{j alpha}`` per tick
in that frame (``xi[k] = (1 - alpha_v) e^{j alpha} xi[k-1] + alpha_v
e^{j d alpha} mu[k-d]``): with the velocity loop on the cone the commands,
the virtual-mass state and the lag are 2-D (real and imaginary parts), and
the servo delay line carries both parts.  The path has ``alpha = 0``.
"""

from __future__ import annotations

import math

import numpy as np

from models._checks import check_range
from models.controller import MIN_LAG_HZ

from .plant_matrices import _error_line, _frame_model

__all__ = ["ControllerDynamics", "controller_dynamics", "assemble_dynamic"]


class ControllerDynamics:
    """Validated controller elements (see the module docstring).

    Attributes
    ----------
    force_filter_hz, virtual_mass, velocity_bandwidth_hz
        The validated values (arrays or None).
    """

    def __init__(self, force_filter_hz, virtual_mass, velocity_bandwidth_hz):
        self.force_filter_hz = force_filter_hz
        self.virtual_mass = virtual_mass
        self.velocity_bandwidth_hz = velocity_bandwidth_hz

    @property
    def active(self):
        """True when any element is on."""
        return (self.force_filter_hz is not None or self.virtual_mass is not None
                or self.velocity_bandwidth_hz is not None)


def controller_dynamics(force_filter_hz=None, virtual_mass=0.0,
                        velocity_bandwidth_hz=None, *, task="path"):
    """Validate the three controller keywords.

    Parameters
    ----------
    force_filter_hz : None or float or array_like
        Force filter cut-off (Hz, >= :data:`models.controller.MIN_LAG_HZ`
        = 1e-6), None = no filter.
    virtual_mass : float or array_like
        Rendered mass (kg; kg m^2 on the cone), >= 0; a scalar 0 = off.
    velocity_bandwidth_hz : None or float or array_like
        Velocity-loop bandwidth (Hz, >= 1e-6), None = ideal.

    Returns
    -------
    ControllerDynamics

    Raises
    ------
    ValueError
        Naming the keyword, its value and the allowed range.
    """
    unit_m = "kg" if task == "path" else "kg m^2"
    ff = None
    if force_filter_hz is not None:
        ff = check_range(force_filter_hz, "force_filter_hz", MIN_LAG_HZ, None,
                         lo_open=False, hi_open=True, unit="Hz")
    vm = check_range(virtual_mass if virtual_mass is not None else 0.0,
                     "virtual_mass", 0.0, None, lo_open=False, hi_open=True,
                     unit=unit_m)
    if vm.ndim == 0 and float(vm) == 0.0:
        vm = None
    vb = None
    if velocity_bandwidth_hz is not None:
        vb = check_range(velocity_bandwidth_hz, "velocity_bandwidth_hz", MIN_LAG_HZ,
                         None, lo_open=False, hi_open=True, unit="Hz")
    return ControllerDynamics(ff, vm, vb)


def _lag_coefficients(cd, T, c, c_tau):
    """``(beta_f, beta_m, alpha_v)`` arrays or None (element off), from
    the sympy discretisations (:func:`symbolic.derive.controller_dynamics`:
    ``1 - exp(-T/tau)``, computed as ``-expm1``)."""
    bf = bm = av = None
    if cd.force_filter_hz is not None:
        bf = -np.expm1(-2.0 * math.pi * cd.force_filter_hz * T)
    if cd.virtual_mass is not None:
        tau = cd.virtual_mass * c * c_tau
        with np.errstate(divide="ignore"):
            bm = np.where(tau > 0, -np.expm1(-T / np.where(tau > 0, tau, 1.0)),
                          1.0)
    if cd.velocity_bandwidth_hz is not None:
        av = -np.expm1(-2.0 * math.pi * cd.velocity_bandwidth_hz * T)
    return bf, bm, av


def extra_state_names(cd, st, human, rotating):
    """Names of the states the elements add (after the tick states)."""
    names = []
    if cd.force_filter_hz is not None and human:
        names.append("f_filt")
    if rotating:
        if cd.virtual_mass is not None:
            names += ["v_m.re", "v_m.im"]
        names += ["w.re", "w.im"]
        names += [f"v.im[k-{i}]" for i in range(1, st.servo_delay_ticks + 1)]
    else:
        if cd.virtual_mass is not None:
            names.append("v_m")
        if cd.velocity_bandwidth_hz is not None:
            names.append("w")
    return names


def tick_dynamic(st, T, be, bm, bh, Kh, human, km, kh, arm, cd, c, c_tau,
                 alpha, *, integrator=True):
    """The per-tick matrices of :func:`assemble_dynamic` before the lifting.

    Returns ``(M, bvec, extra)``: ``M`` (``shape + (nt, nt)``), ``bvec``
    (``shape + (N, nt)``, the input vector of tick ``i`` of a frame) and the
    names of the element states (after the tick states).
    ``integrator=False`` leaves out the 1 of ``e[k+1] = e[k] + ...`` at
    ``M[..., 0, 0]``: ``M`` is then linear in ``(be, bh)`` and ``bvec`` in
    ``bm`` (the m x m assembly of :mod:`symbolic.fixture_mimo`).
    """
    shape = bm.shape
    d, N = st.servo_delay_ticks, st.sensor_ticks
    nt0 = st.n_tick
    rotating = alpha is not None and cd.velocity_bandwidth_hz is not None
    extra = extra_state_names(cd, st, human, rotating)
    nt = nt0 + len(extra)
    idx = {name: nt0 + i for i, name in enumerate(extra)}
    bf, bmv, av = _lag_coefficients(cd, T, c, c_tau)
    M = np.zeros(shape + (nt, nt))
    bvec = np.zeros(shape + (N, nt))
    # rows are (state coefficients, input coefficients per frame tick)

    def row():
        return np.zeros(shape + (nt,)), np.zeros(shape + (N,))

    # the operator's force f_h (force units)
    fh = np.zeros(shape + (nt,))
    if human:
        fh[..., st.human_index] -= Kh
    if arm is not None:
        for col, coef in zip((0, d + 1, d + 2), arm):
            fh[..., col] -= coef
    if "f_filt" in idx:
        bf = np.broadcast_to(bf, shape)
        y = bf[..., None] * fh
        y[..., idx["f_filt"]] += 1.0 - bf
        M[..., idx["f_filt"], :] = y
    else:
        y = fh
    kh_ = 1.0 if kh is None else kh
    # massless command v*: real part (and imaginary part when rotating)
    vr_s, vr_x = row()
    vr_s[..., 0] = be
    if rotating:
        vr_s += bh[..., None] * y
        ph = alpha[..., None] * (st.latency_frames * N + np.arange(N))
        vr_x[...] = bm[..., None] * np.cos(ph)
        vi_s, vi_x = row()
        vi_x[...] = bm[..., None] * np.sin(ph)
        parts = [(vr_s, vr_x), (vi_s, vi_x)]
    else:
        vr_s += (bh * kh_)[..., None] * y
        vr_x[...] = bm[..., None] * (1.0 if km is None else km)
        parts = [(vr_s, vr_x)]
    # virtual mass (turning frame: real coefficient, no rotation)
    if cd.virtual_mass is not None:
        keys = ["v_m.re", "v_m.im"] if rotating else ["v_m"]
        new = []
        bmv = np.broadcast_to(bmv, shape)
        for key, (ps, px) in zip(keys, parts):
            ps2 = bmv[..., None] * ps
            ps2[..., idx[key]] += 1.0 - bmv
            px2 = bmv[..., None] * px
            M[..., idx[key], :] = ps2
            bvec[..., idx[key]] = px2
            new.append((ps2, px2))
        parts = new
    # servo delay line: new v[k-1] = mu[k]; out = mu[k-d]
    lines = [list(range(1, d + 1))]
    if rotating:
        lines.append([idx[f"v.im[k-{i}]"] for i in range(1, d + 1)])
    outs = []
    for (ps, px), line in zip(parts, lines):
        if d == 0:
            outs.append((ps, px))
            continue
        M[..., line[0], :] = ps
        bvec[..., line[0]] = px
        for i in range(1, d):
            M[..., line[i], line[i - 1]] = 1.0
        o_s, o_x = row()
        o_s[..., line[-1]] = 1.0
        outs.append((o_s, o_x))
    # velocity loop and the rate of the error
    if rotating:
        (ur_s, ur_x), (ui_s, ui_x) = outs
        cd_, sd_ = np.cos(d * alpha), np.sin(d * alpha)
        wr_s = cd_[..., None] * ur_s - sd_[..., None] * ui_s
        wr_x = cd_[..., None] * ur_x - sd_[..., None] * ui_x
        wi_s = sd_[..., None] * ur_s + cd_[..., None] * ui_s
        wi_x = sd_[..., None] * ur_x + cd_[..., None] * ui_x
        ca, sa = np.cos(alpha), np.sin(alpha)
        av = np.broadcast_to(av, shape)
        g = 1.0 - av
        xr_s = av[..., None] * wr_s
        xi_s = av[..., None] * wi_s
        xr_s[..., idx["w.re"]] += g * ca
        xr_s[..., idx["w.im"]] -= g * sa
        xi_s[..., idx["w.re"]] += g * sa
        xi_s[..., idx["w.im"]] += g * ca
        xr_x = av[..., None] * wr_x
        xi_x = av[..., None] * wi_x
        M[..., idx["w.re"], :] = xr_s
        M[..., idx["w.im"], :] = xi_s
        bvec[..., idx["w.re"]] = xr_x
        bvec[..., idx["w.im"]] = xi_x
        safe = np.where(alpha != 0, alpha, 1.0)
        k0r = np.where(alpha != 0, np.sin(alpha) / safe, 1.0)
        k0i = np.where(alpha != 0, (1.0 - np.cos(alpha)) / safe, 0.0)
        rate_s = k0r[..., None] * xr_s - k0i[..., None] * xi_s
        rate_x = k0r[..., None] * xr_x - k0i[..., None] * xi_x
    else:
        u_s, u_x = outs[0]
        if cd.velocity_bandwidth_hz is not None:
            a_ = np.broadcast_to(av, shape)
            w_s = a_[..., None] * u_s
            w_s[..., idx["w"]] += 1.0 - a_
            w_x = a_[..., None] * u_x
            M[..., idx["w"], :] = w_s
            bvec[..., idx["w"]] = w_x
            rate_s, rate_x = w_s, w_x
        else:
            rate_s, rate_x = u_s, u_x
    M[..., 0, :] = T * rate_s
    if integrator:
        M[..., 0, 0] += 1.0
    bvec[..., 0] = T * rate_x
    _error_line(M, d, st.error_line)
    return M, bvec, extra


def assemble_dynamic(st, T, be, bm, bh, Kh, s, human, kind, km, kh, arm, cd,
                     c, c_tau, alpha):
    r"""Matrices of the tick model with the controller elements.

    Parameters as :func:`symbolic.plants._assemble`, plus ``cd``
    (:class:`ControllerDynamics`), ``c`` and ``c_tau`` (arrays of the
    broadcast shape) and ``alpha`` (the per-tick turn ``c F T`` of the cone,
    array, or None for the path).

    Per tick (state at tick ``k`` before the update; ``x`` the input):

    .. math::

        f_h &= -K_h e[k-d_h] - (c_0 e[k] + c_1 e[k-1] + c_2 e[k-2]),\\
        y[k] &= y[k-1] + \beta_f (f_h - y[k-1]),\\
        v^* &= \beta_e e + \kappa_m(i) \beta_m x + \kappa_h \beta_h y[k],\\
        \mu[k] &= \mu[k-1] + \beta_m' (v^* - \mu[k-1]),\\
        w[k] &= w[k-1] + \alpha_v (\mu[k-d] - w[k-1]),\qquad
        e[k+1] = e[k] + T w[k],

    each element replaced by the identity when off.  With the velocity loop
    on the cone the terms carry phases instead of ``kappa`` (module
    docstring).  Returns ``(A, B, C, D, names)``.
    """
    shape = bm.shape
    N = st.sensor_ticks
    nt0 = st.n_tick
    M, bvec, extra = tick_dynamic(st, T, be, bm, bh, Kh, human, km, kh, arm, cd,
                                  c, c_tau, alpha)
    nt = nt0 + len(extra)
    # lifting over the frame: Gam = sum_i M^(N-1-i) b_i
    bvec = np.moveaxis(bvec, -2, 0)  # (N, ..., nt)
    Phi = M if N == 1 else np.linalg.matrix_power(M, N)
    Gam = bvec[0]
    for i in range(1, N):
        Gam = (M @ Gam[..., None])[..., 0] + bvec[i]
    sidx = st.sensor_index
    if not st.merged:
        sidx = nt + st.latency_frames - 1
    base = list(st.state_names())
    names = base[:nt0] + extra + base[nt0:]
    return _frame_model(Phi, Gam, s, shape, nt, st.frame_line, sidx, kind) + (tuple(names),)
