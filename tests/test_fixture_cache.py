"""Tests of the on-disk cache of fixture derivations, symbolic/fixture_cache.py.

References: the uncached sympy derivation of the same fixture (a process
with ``VFSTAB_NO_CACHE=1``, or a fresh instance with the cache off): the
cached functions are the lambdified source, so results must be bitwise
equal; entries forged here (checksum = sha256 of the canonical JSON of key
and payload, :func:`symbolic.cache._checksum`) for the corrupt and stale
cases.  The fixtures are the cheap ones (a point, perfect user: 0.25 s of
sympy; a line), so that no test runs the seconds-long tube derivation.
"""

import gc
import json
import os
import subprocess
import sys
import weakref
from pathlib import Path

import numpy as np
import pytest

from models.fixtures import Line, Point
from symbolic import cache, fixture_cache
from symbolic.fixture_mimo import fixture_mimo_arrays, matrix_coefficients

ROOT = Path(__file__).resolve().parents[1]
ARGS = (0.004, 0.3, 0.5, 2.0, 22360.68, 300.0)  # c, c_tau, k_d, F, s, K_h
DESIGN = dict(c=0.004, c_tau=0.3, k_d=0.1, force=2.0, servo_period=1 / 300,
              sensor_period=1 / 300, sensor_latency=1 / 300, error_scale=22360.68)


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """An empty cache folder of this test (the disk cache itself: the
    built-in fixtures' shipped derivations ignored, tests/test_fixture_shipped.py)."""
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "c"))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    monkeypatch.setenv(cache.ENV_SHIPPED, "0")
    return tmp_path / "c"


def _entries(folder):
    return sorted(folder.glob(f"{fixture_cache.PREFIX}*.json"))


def _count():
    return sum(fixture_cache.DERIVATIONS.values())


def _scaled_point(k):
    """A point whose error vector is scaled by ``k`` (a changed expression:
    ``B_m`` scales by ``k``)."""
    fx = Point()
    fx.u_expr = k * fx.u_expr
    return fx


def test_new_instance_reads_the_entry_and_derives_nothing(fresh, monkeypatch):
    first = fixture_mimo_arrays(Point(), "perfect", **DESIGN)
    assert len(_entries(fresh)) == 2  # coefficients, and the (static) tick matrices
    n0 = _count()
    import sympy

    def no_sympy(*a, **k):
        raise AssertionError("sympy derivation run although the entry is valid")
    monkeypatch.setattr(sympy, "lambdify", no_sympy)
    monkeypatch.setattr("symbolic.fixture_derive.fixture_rate", no_sympy)
    again = fixture_mimo_arrays(Point(), "perfect", **DESIGN)  # a new instance
    assert _count() == n0
    np.testing.assert_array_equal(again.A, first.A)
    np.testing.assert_array_equal(again.B, first.B)


def test_second_process_reuses_the_entry(fresh):
    # the parent derives (and writes); a new process with sympy's lambdify
    # and the rate disabled gives bitwise the same loop and derives nothing
    ref = fixture_mimo_arrays(Point(), "perfect", **DESIGN).A
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{cache.ENV_DIR: str(fresh)})
    code = ("import json, sympy, numpy as np\n"
            "import symbolic.fixture_derive as fd\n"
            "def no(*a, **k): raise AssertionError('derived')\n"
            "sympy.lambdify = no; fd.fixture_rate = no\n"
            "from models.fixtures import Point\n"
            "from symbolic import fixture_cache\n"
            "from symbolic.fixture_mimo import fixture_mimo_arrays\n"
            f"A = fixture_mimo_arrays(Point(), 'perfect', **{DESIGN!r}).A\n"
            "print(json.dumps([A.tolist(), fixture_cache.DERIVATIONS]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    A, derived = json.loads(out.stdout)
    assert derived == {}
    np.testing.assert_array_equal(np.array(A), ref)


def test_changed_expression_misses_and_gets_its_own_loop(fresh):
    f1 = matrix_coefficients(Point(), "perfect")(*ARGS)[1]
    n0 = _count()
    f2 = matrix_coefficients(_scaled_point(2), "perfect")(*ARGS)[1]
    assert _count() == n0 + 1 and len(_entries(fresh)) == 2
    np.testing.assert_allclose(f2, 2 * f1, rtol=1e-15)  # B_m linear in u
    # a user's own fixture (module:attribute) is keyed by its structure too:
    # the same expressions in a file hit, an edited file misses
    from models.fixtures.registry import resolve_fixture

    mod = fresh.parent / "my_point.py"
    mod.write_text("from models.fixtures import Point\n"
                   "def make(k=1.0):\n    fx = Point()\n    fx.u_expr = k * fx.u_expr\n"
                   "    return fx\n")
    n1 = _count()
    same = matrix_coefficients(resolve_fixture(f"{mod}:make", {"k": 2}), "perfect")(*ARGS)[1]
    assert _count() == n1  # the expressions of _scaled_point(2): a hit
    np.testing.assert_allclose(same, f2, rtol=1e-15)
    other = matrix_coefficients(resolve_fixture(f"{mod}:make", {"k": 3}), "perfect")(*ARGS)[1]
    assert _count() == n1 + 1
    np.testing.assert_allclose(other, 3 * f1, rtol=1e-15)


def test_structure_key_sees_expressions_pose_and_timing_not_names():
    a, b = Point(), Point()
    b.name = "another name"
    assert fixture_cache.structure_key(a) == fixture_cache.structure_key(b)
    assert fixture_cache.structure_key(_scaled_point(2)) != fixture_cache.structure_key(a)
    c = Point()
    c.sigma0 = 0.5
    assert fixture_cache.structure_key(c) != fixture_cache.structure_key(a)

    class Shifted(Point):  # the same expressions, another pose
        def pose(self, sigma, e):
            p, z, prm = super().pose(sigma, e)
            return p + z, z, prm
    assert fixture_cache.structure_key(Shifted()) != fixture_cache.structure_key(a)

    class Opaque(Point):  # a pose without a symbolic form: not keyed
        def pose(self, sigma, e):
            raise TypeError("numbers only")
    assert fixture_cache.structure_key(Opaque()) is None


@pytest.mark.parametrize("damage", ["garbage", "truncated", "payload edited",
                                    "checksum edited", "empty", "uncompilable",
                                    "stale sympy", "stale source"])
def test_corrupt_or_stale_entry_is_rebuilt_not_trusted(fresh, damage):
    ref = matrix_coefficients(Point(), "perfect")(*ARGS)
    (path,) = _entries(fresh)
    good = path.read_text()
    entry = json.loads(good)
    fns = entry["payload"]["functions"]
    name = "m:0:0"
    if damage == "garbage":
        path.write_bytes(b"\x00\xff not json")
    elif damage == "truncated":
        path.write_text(good[: len(good) // 2])
    elif damage == "payload edited":  # a wrong coefficient, old checksum
        fns[name][0] = fns[name][0].replace("return ", "return 1 + ")
        path.write_text(json.dumps(entry))
    elif damage == "checksum edited":
        entry["sha256"] = "0" * 64
        path.write_text(json.dumps(entry))
    elif damage == "empty":
        path.write_text("")
    else:
        if damage == "uncompilable":  # valid checksum, a name numpy lacks
            fns[name][0] = "def _lambdifygenerated(*a):\n    return undefined_name\n"
        else:  # another sympy or derivation source: stale; a wrong value would show
            field = "sympy" if damage == "stale sympy" else "fixture_sources_sha256"
            entry["key"][field] = "0.0.1"
            fns[name][0] = fns[name][0].replace("return ", "return 1 + ")
        entry["sha256"] = cache._checksum(entry["key"], entry["payload"])
        path.write_text(json.dumps(entry))
    n0 = _count()
    again = matrix_coefficients(Point(), "perfect")(*ARGS)
    assert _count() == n0 + 1  # derived again
    for got, want in zip(again, ref):
        np.testing.assert_array_equal(got, want)
    assert json.loads(path.read_text()) == json.loads(good)  # rewritten whole
    n1 = _count()
    matrix_coefficients(Point(), "perfect")(*ARGS)
    assert _count() == n1  # and valid again


def test_cached_functions_are_bitwise_the_uncached_derivation(fresh, monkeypatch):
    # scalar route (decoupled check, rotation factors) and m x m route; the
    # reference is a fresh instance with the cache off
    fixture_cache.DERIVATIONS.clear()
    from symbolic.plants import plant_arrays

    kw = dict(DESIGN, human_gain=300.0, human_delay=0.15)
    warm = (plant_arrays(Line(), "human", **kw).A, fixture_mimo_arrays(Point(), "perfect",
                                                                          **DESIGN).A)
    assert set(fixture_cache.DERIVATIONS) >= {"decoupled", "matrix_coefficients"}
    read = (plant_arrays(Line(), "human", **kw).A, fixture_mimo_arrays(Point(), "perfect",
                                                                          **DESIGN).A)
    monkeypatch.setenv(cache.ENV_DISABLE, "1")
    cold = (plant_arrays(Line(), "human", **kw).A, fixture_mimo_arrays(Point(), "perfect",
                                                                          **DESIGN).A)
    for x, y, z in zip(warm, read, cold):
        np.testing.assert_array_equal(x, z)
        np.testing.assert_array_equal(y, z)


def test_disabled_cache_writes_nothing(fresh, monkeypatch):
    monkeypatch.setenv(cache.ENV_DISABLE, "1")
    matrix_coefficients(Point(), "perfect")
    assert not fresh.exists()


def test_clear_cache_removes_fixture_entries(fresh):
    matrix_coefficients(Point(), "perfect")
    other = fresh / "unrelated.txt"
    other.write_text("keep")
    assert cache.clear_cache() == 1
    assert not _entries(fresh) and other.read_text() == "keep"


def test_coefficients_are_held_by_the_instance_not_a_table_by_id(fresh):
    # the earlier table was keyed by id(fixture) and never emptied (each
    # fixture kept alive for ever); now the functions live on the instance
    # and a dead fixture's id, recycled, cannot reach them
    fx = Point()
    ref = weakref.ref(fx)
    matrix_coefficients(fx, "perfect")(*ARGS)
    del fx
    gc.collect()
    assert ref() is None
    got = {}
    for k in (1, 2, 1):  # new objects, ids may be reused
        fx = _scaled_point(k)
        got.setdefault(k, []).append(matrix_coefficients(fx, "perfect")(*ARGS)[1])
        del fx
    gc.collect()
    base = got[1][0]
    for k, vals in got.items():
        for v in vals:
            np.testing.assert_allclose(v, k * base, rtol=1e-15)
