"""Plant matrices of any fixture through the generic derivation (issue 14).

:func:`symbolic.plants.plant_arrays` (and with it every function of
:mod:`symbolic.plants` and the whole of :mod:`analysis`) takes a
:class:`models.fixtures.Fixture` as its ``task``: the coefficients come from
:func:`fixture_derivation` (:func:`symbolic.fixture_derive.decoupled_coefficients`
and the per-tick factors of a uniformly moving reference,
:func:`symbolic.fixture_derive.fixture_rotation_factor`), assembled by the
same shift-register code (``symbolic.plants._assemble``) with the same
checks.  :func:`fixture_plant_arrays` is that call under its earlier name.

Scope (stated, not hidden):

* fixtures whose linearised loop is ``m`` decoupled copies of one scalar
  loop (``B = beta I``: line, plane, point, sphere, a straight tube, the
  paper's two); the matrices are those of one copy, and a coupled fixture
  (a turning tube frame) is refused by the scalar route with a ValueError
  naming it;
* a curved reference whose motion is not uniform (the sine path, a general
  curve) is linearised at its start with the frozen (straight) model, as
  today's ``"path"``; the time-varying analysis is not here;
* the controller elements (force filter, virtual mass, velocity loop) of
  :mod:`symbolic.controller`; the velocity loop not with rotation factors (refused).

The coupled (``m x m``) loop of any fixture is
:func:`symbolic.fixture_mimo.fixture_mimo_arrays`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .fixture_derive import decoupled_derivation, fixture_rotation_factor

__all__ = ["FixtureDerivation", "fixture_derivation", "fixture_plant_arrays", "unit_family"]


def unit_family(fixture):
    """``"rcm"`` for an orientation fixture (rad, N m), else ``"path"``
    (:func:`models.fixtures.registry.unit_family`)."""
    from models.fixtures.registry import unit_family as _uf

    return _uf(fixture)


@dataclass(frozen=True)
class FixtureDerivation:
    """The numeric derivation of a fixture and user, in the form
    :func:`symbolic.cache.numeric_derivation` gives the paper's two.

    Attributes
    ----------
    coefficients : callable
        ``(c, c_tau, k_d, force, error_scale, human_gain) -> (beta_e,
        beta_m, beta_h)`` of one decoupled copy.
    rotation, rotation_h : callable or None
        Per-tick factors of the fixture's and the human's terms,
        ``f(c, c_tau, k_d, force, error_scale, human_gain, T, age)``; None
        when identically 1 (a reference at rest or straight).
    beta_e_zero : bool
        ``beta_e`` vanishes identically (sympy).
    """

    fixture: object
    user: str
    coefficients: object
    rotation: object
    rotation_h: object
    beta_e_zero: bool


def fixture_derivation(fixture, user):
    """The :class:`FixtureDerivation` of ``fixture`` (cached on the instance,
    and its sympy part on disk: :mod:`symbolic.fixture_cache`).

    Raises
    ------
    ValueError
        A fixture whose error components couple (named: the ``m x m``
        plants are not here), or a bad ``user``.
    """
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")
    cache = fixture.__dict__.setdefault("_vfstab_derivations", {})
    got = cache.get(user)
    if isinstance(got, str):  # refused before: the same message, not derived again
        raise ValueError(got)
    if got is None:
        from .fixture_derive import check_reference

        check_reference(fixture)
        coeff, coupled, zero = decoupled_derivation(fixture, user)
        if coupled is not None:
            from models.fixtures.registry import refuse_coupled

            exc = ValueError(f"fixture {fixture.name!r}: {coupled}")
            try:
                refuse_coupled(fixture, "the linear model (symbolic.plant_arrays)")
            except ValueError as refusal:
                cache[user] = str(refusal)
                raise refusal from exc
        one = fixture.m == 1
        rot_m = fixture_rotation_factor(fixture, user, "m") if one else None
        rot_h = fixture_rotation_factor(fixture, user, "h") \
            if (one and user == "human") else None
        got = FixtureDerivation(fixture, user, coeff, rot_m, rot_h, zero)
        cache[user] = got
    return got


def fixture_plant_arrays(fixture, user, **keywords):
    """:func:`symbolic.plants.plant_arrays` with a fixture as the task.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : {"perfect", "human"}
    **keywords
        As :func:`symbolic.plants.plant_arrays` (units of the fixture's
        family: m and N, or rad and N m).
    force_filter_hz, virtual_mass, velocity_bandwidth_hz
        As :func:`symbolic.plants.plant_arrays` (``velocity_bandwidth_hz``
        is refused for a fixture with rotation factors).

    Returns
    -------
    PlantArrays
        Of one of the fixture's ``m`` decoupled copies.

    Raises
    ------
    ValueError
        As :func:`symbolic.plants.plant_arrays`, and for a fixture whose
        error components are coupled (its loop is
        :func:`symbolic.fixture_mimo.fixture_mimo_arrays`).
    """
    from .plants import plant_arrays

    return plant_arrays(fixture, user, **keywords)
