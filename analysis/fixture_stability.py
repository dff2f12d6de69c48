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

__all__ = ["fixture_stable_kd_intervals"]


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
        mapped from ``g``; ``design`` names the fixture.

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
    pa1 = fixture_plant_arrays(fixture, user, kind="loop", k_d=0.5, **keywords)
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
    return dataclasses.replace(
        st, parameter="k_d", intervals=intervals, crossings=crossings, bounds=(0.0, 1.0),
        design=design,
        note=st.note + "; mapped from g = k_d / (1 - k_d) (the loop is g L_1, checked)")
