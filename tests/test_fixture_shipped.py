"""Tests of the built-in fixtures' shipped derivations
(symbolic/_fixture_shipped.py, symbolic/fixture_cache.py "Shipped derivations
of the built-in fixtures").

References: the sympy derivation itself, run afresh here on a new instance
(its generated source and values must equal the shipped ones, and the
functions give bitwise the same numbers); the sha256 of the derivation's
sources and the fixtures' structure keys for the keys (recomputed here);
entries forged here (the checksum is the sha256 of the canonical JSON of key
and payload, :func:`symbolic.cache._checksum`) for stale and damaged copies.
"""

import copy

import numpy as np
import pytest

from models.fixtures import Line, Point
from models.fixtures.registry import _builtin
from symbolic import cache, fixture_cache as fc
from symbolic.fixture_derive import decoupled_derivation, fixture_tick_matrices
from symbolic.fixture_mimo import matrix_coefficients


@pytest.fixture
def shipped_on(tmp_path, monkeypatch):
    """Shipped entries on, an empty cache folder of this test."""
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "c"))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    monkeypatch.delenv(cache.ENV_SHIPPED, raising=False)
    return tmp_path / "c"


def _count():
    return sum(fc.DERIVATIONS.values())


def test_every_shipped_entry_is_current_and_used(shipped_on, monkeypatch):
    # a failure here: the fixture derivation or a built-in changed; run
    # python -c "from symbolic.fixture_cache import write_shipped; write_shipped()"
    entries = fc._shipped_entries()
    structures = {fc.structure_key(_builtin(n, {})): n for n in fc.SHIPPED_FIXTURES}
    assert None not in structures and len(structures) == len(fc.SHIPPED_FIXTURES)
    for name, entry in entries.items():
        k = entry["key"]
        assert k["structure"] in structures, name  # no entry of another fixture
        # the key recomputed from the current sources, without the versions
        assert k == fc._shipped_key(fc._key(k["structure"], k["user"], k["item"],
                                            k["options"])), name
        assert name == fc._name(k["structure"], k["user"], k["item"], k["options"])
        assert fc._from_shipped(name, fc._key(k["structure"], k["user"], k["item"],
                                              k["options"])) is not None, name
    # every derivation of the default analyses is among them: nothing derived
    # in sympy, nothing written to the (empty) cache folder (the instances
    # built first: a tube lambdifies its own geometry)
    fixtures = [(_builtin(n, {}), user) for n in fc.SHIPPED_FIXTURES
                for user in ("perfect", "human")]
    import sympy

    def no_sympy(*a, **k):
        raise AssertionError("sympy derivation run although a shipped entry is current")
    monkeypatch.setattr(sympy, "lambdify", no_sympy)
    monkeypatch.setattr("symbolic.fixture_derive.fixture_rate", no_sympy)
    n0 = _count()
    for fixture, user in fixtures:
        fc._default_derivations(fixture, user)
    assert _count() == n0 and not shipped_on.exists()
    # each of the default fixtures has its entries (both users)
    users = {(entries[e]["key"]["structure"], entries[e]["key"]["user"]) for e in entries}
    assert users == {(s, u) for s in structures for u in ("perfect", "human")}


# the cheapest entry of each kind (0.01-0.1 s of sympy each)
_CHEAP = [
    ("line", "perfect", lambda f, u: decoupled_derivation(f, u)),
    ("point", "human", lambda f, u: matrix_coefficients(f, u)),
    ("plane", "human", lambda f, u: fixture_tick_matrices(f, u)),
    ("line", "human", lambda f, u: __import__("symbolic.fixture_derive", fromlist=["x"])
     .fixture_rotation_factor(f, u, term="h")),
]


@pytest.mark.parametrize("name, user, derive", _CHEAP,
                         ids=["decoupled", "matrix_coefficients", "tick_matrices",
                              "rotation_factor"])
def test_a_cheap_entry_rederives_to_the_same_source(shipped_on, monkeypatch, name, user,
                                                    derive):
    # derived afresh in sympy (the recording of write_shipped, a new
    # instance): the generated source and the values are the shipped ones
    record = {}
    monkeypatch.setattr(fc, "_RECORD", record)
    n0 = _count()
    derive(_builtin(name, {}), user)
    assert _count() > n0 and record
    entries = fc._shipped_entries()
    for fname, (key, payload) in record.items():
        assert entries[fname]["key"] == fc._shipped_key(key)
        assert entries[fname]["payload"] == payload
        # and the compiled shipped functions give the lambdified numbers
        fns, values = fc._from_shipped(fname, key)
        assert values == payload["values"]
        rng = np.random.default_rng(3)
        args = (rng.uniform(0.001, 5, 16), rng.uniform(0, 1, 16), rng.uniform(0, 0.99, 16),
                rng.uniform(0.1, 5, 16), rng.uniform(1, 3e4, 16), rng.uniform(0, 500, 16))
        for fn_name, fn in fns.items():
            if fn is None or fn.__code__.co_argcount != 6:
                continue
            fresh = cache._compile(*payload["functions"][fn_name])
            np.testing.assert_array_equal(_values(fn(*args)), _values(fresh(*args)))


def _values(out, n=16):
    """A function's result (a number, an array or a list of them) as one
    (k, n) array."""
    parts = out if isinstance(out, (list, tuple)) else [out]
    return np.array([np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in parts])


def _forge(entry, edit):
    e = copy.deepcopy(entry)
    edit(e)
    return e


def _resign(e):
    e["sha256"] = cache._checksum(e["key"], e["payload"])


def _line_entry():
    """The name, current key and shipped entry of the line's perfect-user
    decoupled derivation."""
    skey = fc.structure_key(Line())
    name = fc._name(skey, "perfect", "decoupled", {})
    return name, fc._key(skey, "perfect", "decoupled", {}), fc._shipped_entries()[name]


@pytest.mark.parametrize("edit", [
    # stale: another derivation source, another fixture source (checksum valid)
    lambda e: (e["key"].update(derive_sha256="0" * 64), _resign(e)),
    lambda e: (e["key"].update(fixture_sources_sha256="0" * 64), _resign(e)),
    lambda e: (e["key"].update(user="human"), _resign(e)),   # another user's entry
    lambda e: (e["key"].update(format=e["key"]["format"] + 1), _resign(e)),
    # damaged: payload edited, checksum not
    lambda e: e["payload"]["values"].update(beta_e_zero=not e["payload"]["values"]
                                            ["beta_e_zero"]),
    lambda e: e.update(sha256="0" * 64),
    # valid checksum over code with a global numpy does not define
    lambda e: (e["payload"]["functions"].update(coefficients=[
        "def _lambdifygenerated(c, c_tau, k_d, F, s, K_h):\n    return [0, os.getpid(), 0]\n",
        "_lambdifygenerated"]), _resign(e)),
    lambda e: e.pop("payload"),
], ids=["derivation", "fixture sources", "user", "format", "payload", "checksum", "globals",
        "truncated"])
def test_stale_or_damaged_shipped_entry_is_never_used(shipped_on, monkeypatch, edit):
    name, key, good = _line_entry()
    assert fc._from_shipped(name, key) is not None
    bad = _forge(good, edit)
    monkeypatch.setattr(fc, "_shipped_entries", lambda: {name: bad})
    assert fc._from_shipped(name, key) is None
    n0 = _count()
    decoupled_derivation(Line(), "perfect")  # a new instance: derived in sympy
    assert _count() == n0 + 1


def test_changed_expression_is_not_the_shipped_entry(shipped_on):
    # a default point whose error vector is scaled by 2: another structure,
    # so derived (B_m doubles), though the default point is shipped
    fx = Point()
    fx.u_expr = 2 * fx.u_expr
    ref = matrix_coefficients(Point(), "perfect")
    n0 = _count()
    scaled = matrix_coefficients(fx, "perfect")
    assert _count() == n0 + 1
    args = (0.004, 0.3, 0.5, 2.0, 22360.68, 300.0)
    np.testing.assert_allclose(scaled(*args)[1], 2 * ref(*args)[1], rtol=1e-15, atol=0)


@pytest.mark.parametrize("var, value", [(cache.ENV_SHIPPED, "0"), (cache.ENV_DISABLE, "1")])
def test_shipped_entries_can_be_ignored(shipped_on, monkeypatch, var, value):
    monkeypatch.setenv(var, value)
    n0 = _count()
    decoupled_derivation(Line(), "perfect")
    assert _count() == n0 + 1
