"""Exact stable ``k_d`` sets of any fixture (issue 14, downstream).

The law depends on ``k_d`` only through ``g = k_d / (1 - k_d)`` (eq. 11
divided by ``1 - k_d``: the projection ``[D_g]`` does not see the scale of
``D_g``), and its linearisation is linear in ``g``; so the fixture loop
broken at its error input is ``L(k_d) = g L_1`` with ``L_1`` the loop at
``g = 1`` (``k_d = 1/2``), checked here at a second ``k_d``.  The exact set
of stable gains ``g`` of ``g L_1`` (:func:`analysis.loops.loop_gain_intervals`,
D-decomposition) maps to ``k_d = g / (1 + g)``.  The plant is
:func:`symbolic.fixture_plants.fixture_plant_arrays` (its scope: fixtures
whose loop is ``m`` decoupled copies; a curved reference without uniform
motion is the frozen straight model), so the set is the exact set of that
linear model, for every one of the ``m`` copies.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["fixture_stable_kd_intervals", "validate_fixture_boundary"]


def _to_kd(g):
    return 1.0 if math.isinf(g) else g / (1.0 + g)


def fixture_stable_kd_intervals(fixture, user="perfect", **keywords):
    """Every interval of ``k_d`` in ``[0, 1)`` on which the fixture's linear
    loop is stable.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    **keywords
        The plant keywords of :func:`symbolic.fixture_plants.fixture_plant_arrays`
        except ``k_d`` and ``kind`` (scalars).

    Returns
    -------
    analysis.stability.StableSet
        ``parameter = "k_d"``, the D-decomposition's intervals and crossings
        mapped from ``g``; ``design`` names the fixture.  A fixture whose
        error components are coupled goes to
        :func:`analysis.mimo.fixture_mimo_stable_kd_intervals` (its ``m x m``
        loop; certified at every size: :mod:`analysis.mimo`).

    Raises
    ------
    ValueError
        ``k_d`` or ``kind`` given; the plant's own errors; a loop that is not
        linear in ``g`` (it would be a bug of the derivation).

    Examples
    --------
    >>> from models.fixtures import Point
    >>> st = fixture_stable_kd_intervals(Point(), c=0.004, c_tau=0.3, force=2.0,
    ...                                  servo_period=1/300, servo_delay=1/300,
    ...                                  sensor_period=1/30, sensor_latency=1/30,
    ...                                  error_scale=22360.68)
    >>> round(st.intervals[0][1], 6)
    0.191743
    """
    import control

    from symbolic.fixture_plants import fixture_plant_arrays

    from .loops import loop_gain_intervals

    for bad in ("k_d", "kind"):
        if bad in keywords:
            raise ValueError(f"{bad}= is not a keyword of fixture_stable_kd_intervals "
                             "(the set is over every k_d in [0, 1), the loop kind is fixed)")
    try:
        pa1 = fixture_plant_arrays(fixture, user, kind="loop", k_d=0.5, **keywords)
    except ValueError as exc:
        if "couples the error components" not in str(exc):
            raise
        from .mimo import fixture_mimo_stable_kd_intervals  # the m x m loop

        return fixture_mimo_stable_kd_intervals(fixture, user, **keywords)
    pa2 = fixture_plant_arrays(fixture, user, kind="loop", k_d=0.2, **keywords)
    g2 = 0.2 / 0.8
    for name in ("A", "C", "D"):
        if not np.allclose(getattr(pa2, name), getattr(pa1, name), rtol=1e-12, atol=0):
            raise ValueError(f"fixture {fixture.name!r}: the loop's {name} depends on k_d")
    if not np.allclose(pa2.B, g2 * pa1.B, rtol=1e-12, atol=1e-300):
        raise ValueError(f"fixture {fixture.name!r}: the loop is not linear in g")
    L1 = control.ss(pa1.A, pa1.B, pa1.C, pa1.D, pa1.dt)
    st = loop_gain_intervals(L1, bounds=(0.0, math.inf))
    intervals = tuple((_to_kd(lo), _to_kd(hi)) for lo, hi in st.intervals)
    crossings = tuple(dataclasses.replace(x, value=_to_kd(x.value)) for x in st.crossings)
    design = dict(fixture=repr(fixture), user=user, **{k: v for k, v in keywords.items()})
    res = dataclasses.replace(
        st, parameter="k_d", intervals=intervals, crossings=crossings, bounds=(0.0, 1.0),
        design=design,
        note=st.note + "; mapped from g = k_d / (1 - k_d) (the loop is g L_1, checked)")
    # L_1 carries the fixture's rotation factors as computed (audit7): NOT
    # certified where their estimated rounding exceeds a tenth of the tolerance
    from .stability.intervals import _with_rotation_check
    from .stability.keywords import _design

    try:
        full = _design(fixture, user, dict(keywords), func="fixture_stable_kd_intervals",
                       exclude=("k_d",))
    except (TypeError, ValueError):  # pragma: no cover (plant_arrays accepted them)
        return res
    return _with_rotation_check(res, fixture, user, full)


def validate_fixture_boundary(fixture, boundary=None, *, factor=0.1, duration=3.0,
                              initial_error=1e-7, **keywords):
    """Check a fixture's linear ``k_d`` boundary with the nonlinear simulator.

    Runs :func:`models.fixtures.simulate_fixture` (perfect user) at
    ``k_d = (1 - factor) k*`` and ``(1 + factor) k*`` with ``k*`` the upper
    end of the first stable piece (:func:`fixture_stable_kd_intervals`), from
    a small ``initial_error`` on every error coordinate, and compares the
    error's peak-to-peak range over the last fifth of the run with that over
    the first fifth (a curved reference's steady offset is not a transient:
    the ranges see the oscillation about it).  Scope: references at rest,
    straight or in uniform motion (a circle); along a reference whose
    curvature changes the offset drifts, and the time-varying analysis
    applies instead.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    boundary : float, optional
        ``k*`` (default: computed).
    factor : float
        Relative offset of the two runs, in (0, 1).
    duration : float
        Simulated time of each run (s).
    initial_error : float
        Initial error (m, or rad): small, so that the runs are linear.
    **keywords
        Plant and simulator keywords (perfect user), as
        :func:`fixture_stable_kd_intervals`; default
        :func:`models.params.paper_design` of the fixture's family.

    Returns
    -------
    dict
        ``boundary``, ``inside`` and ``outside`` (the two ``k_d``),
        ``ratio_inside``, ``ratio_outside`` (late over early range) and
        ``agrees`` (True when the inside run decays and the outside run
        grows).
    """
    if not 0 < factor < 1:
        raise ValueError(f"factor={factor!r} is outside (0, 1)")
    from models.fixtures import simulate_fixture
    from models.params import paper_design
    from symbolic.fixture_plants import unit_family

    keys = ("c", "c_tau", "force", "servo_period", "servo_delay", "sensor_period",
            "sensor_latency", "error_scale")
    base = {k: v for k, v in paper_design(unit_family(fixture), "perfect").items() if k in keys}
    keywords = {**base, **keywords}
    if boundary is None:
        st = fixture_stable_kd_intervals(fixture, "perfect", **keywords)
        if not st.intervals:
            raise ValueError(f"fixture {fixture.name!r}: no stable k_d to validate")
        boundary = st.intervals[0][1]
    out = dict(boundary=float(boundary))
    for side, kd in (("inside", (1 - factor) * boundary), ("outside", (1 + factor) * boundary)):
        run = simulate_fixture(fixture, duration=duration, k_d=min(kd, 0.999),
                               initial_error=[initial_error] * fixture.m,
                               divergence_bound=1e6 * initial_error, **keywords)
        n5 = max(2, len(run.error) // 5)
        early = np.ptp(run.error[:n5], axis=0).max()
        late = np.ptp(run.error[-n5:], axis=0).max()
        out[side] = float(kd)
        out["ratio_" + side] = float(late / early)
    out["agrees"] = out["ratio_inside"] < 1.0 < out["ratio_outside"]
    return out
