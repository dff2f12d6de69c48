"""Tests of the on-disk derivation cache, symbolic/cache.py.

References: the uncached sympy derivation (symbolic.derive's lambdified
functions, whose source the cache stores: results must be bitwise equal);
the entry format written out here (checksum = sha256 of the canonical JSON
of key and payload) to forge corrupt and stale entries; the XDG base
directory specification and the platform conventions for the location.
"""

import hashlib
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symbolic import cache
from symbolic.derive import linearise, numeric_coefficients, numeric_rotation_factor

ROOT = Path(__file__).resolve().parents[1]
PAIRS = [("path", "perfect"), ("path", "human"), ("rcm", "perfect"), ("rcm", "human")]


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """An empty cache folder of this test, and no derivation in memory."""
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "c"))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    monkeypatch.setenv(cache.ENV_SHIPPED, "0")  # the cache itself, not the shipped code
    cache.numeric_derivation.cache_clear()
    yield tmp_path / "c"
    cache.numeric_derivation.cache_clear()


def _entry(folder, task="path", user="perfect"):
    return folder / f"derivation-{task}-{user}.json"


def _args(rng, n=64):
    return (rng.uniform(0.1, 10, n), rng.uniform(0, 1, n), rng.uniform(0, 0.99, n),
            rng.uniform(0.1, 5, n), rng.uniform(0.5, 2e3, n), rng.uniform(0, 500, n))


def _reload(task="path", user="perfect"):
    cache.numeric_derivation.cache_clear()
    return cache.numeric_derivation(task, user)


@pytest.mark.slow
@pytest.mark.parametrize("task,user", PAIRS)
def test_cached_functions_are_bitwise_the_uncached_derivation(fresh, task, user):
    first = cache.numeric_derivation(task, user)
    assert first.source == "derived" and _entry(fresh, task, user).is_file()
    again = _reload(task, user)
    assert again.source == "disk"
    coeff = numeric_coefficients(task, user)
    rot = numeric_rotation_factor(task, user)
    rng = np.random.default_rng(3)
    args = _args(rng)
    for got, ref in zip(again.coefficients(*args), coeff(*args)):
        np.testing.assert_array_equal(np.asarray(got, float), np.asarray(ref, float))
    assert again.beta_e_zero == bool(linearise(task, user).beta_e == 0)
    if rot is None:
        assert again.rotation is None
    else:
        age = np.arange(12)[:, None]
        T = 1 / 300
        np.testing.assert_array_equal(again.rotation(*args, T, age), rot(*args, T, age))
    stored = json.loads(_entry(fresh, task, user).read_text())
    assert stored["payload"]["coefficients"] == inspect.getsource(coeff)


@pytest.mark.slow
def test_entry_key_names_structure_and_versions(fresh):
    cache.numeric_derivation("rcm", "human")
    key = json.loads(_entry(fresh, "rcm", "human").read_text())["key"]
    # the derivation's two source files (derive.py builds on timing.py's
    # Structure: a change of either makes every entry stale)
    src = b"".join((ROOT / "symbolic" / name).read_bytes()
                   for name in ("derive.py", "timing.py"))
    assert key["derive_sha256"] == hashlib.sha256(src).hexdigest()
    import sympy

    assert key["sympy"] == sympy.__version__
    assert (key["task"], key["user"]) == ("rcm", "human")
    assert "vfstab" in key and key["format"] == 1


@pytest.mark.parametrize("damage", ["garbage", "truncated", "payload edited",
                                    "checksum edited", "empty", "uncompilable"])
def test_corrupt_entry_is_rebuilt_not_trusted(fresh, damage):
    cache.numeric_derivation("path", "perfect")
    path = _entry(fresh)
    good = path.read_text()
    entry = json.loads(good)
    if damage == "garbage":
        path.write_bytes(b"\x00\xff not json")
    elif damage == "truncated":
        path.write_text(good[: len(good) // 2])
    elif damage == "payload edited":  # a wrong coefficient, old checksum
        entry["payload"]["coefficients"] = entry["payload"]["coefficients"].replace(
            "return [", "return [1 + ")
        path.write_text(json.dumps(entry))
    elif damage == "checksum edited":
        entry["sha256"] = "0" * 64
        path.write_text(json.dumps(entry))
    elif damage == "empty":
        path.write_text("")
    else:  # valid checksum over source that is not a function of numpy names
        entry["payload"]["coefficients"] = "def _lambdifygenerated(*a):\n    return undefined_name\n"
        entry["sha256"] = cache._checksum(entry["key"], entry["payload"])
        path.write_text(json.dumps(entry))
    again = _reload()
    assert again.source == "derived"
    ref = numeric_coefficients("path", "perfect")(0.004, 0.3, 0.5, 2.0, 1.0, 0.0)
    assert again.coefficients(0.004, 0.3, 0.5, 2.0, 1.0, 0.0) == ref
    assert json.loads(path.read_text()) == json.loads(good)  # rewritten whole
    assert _reload().source == "disk"


@pytest.mark.parametrize("field,value", [("sympy", "0.0.1"), ("vfstab", "9.9"),
                                         ("derive_sha256", "f" * 64), ("format", 0),
                                         ("user", "human")])
def test_stale_entry_is_rebuilt(fresh, field, value):
    # an entry of another sympy / package / derivation source, with a valid
    # checksum over its own key: stale, not corrupt
    cache.numeric_derivation("path", "perfect")
    path = _entry(fresh)
    entry = json.loads(path.read_text())
    entry["key"][field] = value
    entry["payload"]["coefficients"] = entry["payload"]["coefficients"].replace(
        "return [", "return [1 + ")  # would show if it were used
    entry["sha256"] = cache._checksum(entry["key"], entry["payload"])
    path.write_text(json.dumps(entry))
    again = _reload()
    assert again.source == "derived"
    assert again.coefficients(0.004, 0.3, 0.5, 2.0, 1.0, 0.0)[0] == 0
    assert json.loads(path.read_text())["key"][field] != value


def test_changed_derivation_source_makes_entries_stale(fresh, monkeypatch):
    cache.numeric_derivation("path", "perfect")
    real = cache._static_key()
    monkeypatch.setattr(cache, "_static_key",
                        lambda: dict(real, derive_sha256="0" * 64))
    assert _reload().source == "derived"


def test_disabled_cache_writes_nothing(fresh, monkeypatch):
    monkeypatch.setenv(cache.ENV_DISABLE, "1")
    assert cache.cache_dir() is None
    nd = cache.numeric_derivation("path", "human")
    assert nd.source == "derived" and not fresh.exists()
    monkeypatch.setenv(cache.ENV_DISABLE, "0")  # "0" and "" keep it on
    assert cache.cache_dir() == fresh


def test_unwritable_folder_still_derives(tmp_path, monkeypatch):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv(cache.ENV_DIR, str(blocker / "sub"))  # cannot be made
    monkeypatch.setenv(cache.ENV_SHIPPED, "0")
    cache.numeric_derivation.cache_clear()
    try:
        nd = cache.numeric_derivation("path", "perfect")
        assert nd.source == "derived"
        assert [float(b) for b in nd.coefficients(0.004, 0.3, 0.5, 2.0, 1.0, 0.0)] \
            == [0.0, -0.0056, 0.0]  # F c k_d (c_tau - 1)/(1 - k_d), by hand
    finally:
        cache.numeric_derivation.cache_clear()


def test_clear_cache_removes_only_its_entries(fresh):
    cache.numeric_derivation("path", "perfect")
    other = fresh / "unrelated.txt"
    other.write_text("keep")
    assert cache.clear_cache() == 1
    assert not _entry(fresh).exists() and other.read_text() == "keep"


def test_bad_task_or_user_names_the_argument(fresh):
    with pytest.raises(ValueError, match="task='cone'"):
        cache.numeric_derivation("cone", "human")
    with pytest.raises(ValueError, match="user='robot'"):
        cache.numeric_derivation("path", "robot")


def test_location_follows_platform_conventions(monkeypatch, tmp_path):
    monkeypatch.delenv(cache.ENV_DIR, raising=False)
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    monkeypatch.setattr(Path, "home", staticmethod(lambda: tmp_path))
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "vfstab"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/dir")  # invalid per XDG
    assert cache.cache_dir() == tmp_path / ".cache" / "vfstab"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert cache.cache_dir() == tmp_path / ".cache" / "vfstab"
    monkeypatch.setattr(sys, "platform", "darwin")
    assert cache.cache_dir() == tmp_path / "Library" / "Caches" / "vfstab"
    monkeypatch.setattr(sys, "platform", "win32")
    monkeypatch.setenv("LOCALAPPDATA", str(tmp_path / "local"))
    assert cache.cache_dir() == tmp_path / "local" / "vfstab" / "Cache"
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"


_HAMMER = r"""
import importlib.util, json, sys, time
from pathlib import Path
# the module alone (stdlib only here), without the package's imports
spec = importlib.util.spec_from_file_location("cache", sys.argv[4])
cache = sys.modules["cache"] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(cache)
role, folder, n = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
path = folder / "derivation-path-perfect.json"
key = cache._key("path", "perfect")
big = "#" + "x" * 200000 + "\n"  # large entries: a torn write would show
payloads = [dict(coefficients=big + f"def f(c, c_tau, k_d, F, s, K_h):\n    return [{v}, 0, 0]\n",
                 coefficients_name="f", rotation=None, rotation_name=None,
                 beta_e_zero=True) for v in (1, 2)]
seen = set()
if role == "writer":
    for i in range(n):
        cache._write(path, key, payloads[i % 2])
else:
    reads, t0 = 0, time.monotonic()
    while reads < n and time.monotonic() - t0 < 60:
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:  # before the first write
            continue
        reads += 1
        got = cache._parse(text, key)
        seen.add("invalid" if got is None else got[0](0, 0, 0, 0, 0, 0)[0])
print(json.dumps(sorted(map(str, seen))))
"""


@pytest.mark.slow
def test_concurrent_writers_and_readers_never_see_a_partial_entry(tmp_path):
    # two processes rewrite one entry (two valid contents, 200 kB each)
    # while two others read it: a reader gets a whole entry or none
    folder = tmp_path / "c"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    procs = [subprocess.Popen([sys.executable, "-c", _HAMMER, role, str(folder), "150",
                               cache.__file__],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                              text=True)
             for role in ("writer", "reader", "writer", "reader")]
    outs = [p.communicate(timeout=120) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    read = set().union(*(json.loads(outs[i][0]) for i in (1, 3)))
    assert "invalid" not in read
    assert read <= {"1", "2"} and read  # the readers saw whole entries
    assert [p.name for p in folder.iterdir()] == ["derivation-path-perfect.json"]


@pytest.mark.slow  # three processes run the sympy derivation
def test_concurrent_processes_derive_into_one_valid_entry(tmp_path):
    # two processes that find no entry both derive and write; each uses its
    # own derivation, and the entry left is whole and valid for a third
    folder = tmp_path / "c"
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{cache.ENV_DIR: str(folder),
                                                     cache.ENV_SHIPPED: "0"})
    env.pop(cache.ENV_DISABLE, None)
    code = ("from symbolic.cache import numeric_derivation as n; d = n('path', 'perfect'); "
            "print(d.source, [float(b) for b in d.coefficients(0.004, 0.3, 0.5, 2.0, 1.0, 0.0)])")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, env=env, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert out.split(" ", 1)[1].strip() == "[0.0, -0.0056, 0.0]"
    third = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, timeout=300)
    assert third.stdout.startswith("disk ") and "[0.0, -0.0056, 0.0]" in third.stdout
    assert [p.name for p in folder.iterdir()] == ["derivation-path-perfect.json"]


def test_warm_analysis_imports_neither_sympy_nor_control_nor_cvxpy(fresh):
    # a stable set and the margins without python-control's cross-check,
    # with a warm cache, need none of the heavy imports (python-control
    # ~1-2 s, cvxpy ~0.7 s, sympy ~0.4 s plus the derivation); they load
    # where their objects are built.  The entry: the payload the derivation
    # writes (write_shipped stores the same _derive payload in the shipped
    # copy, which test_shipped checks is current), written as the cache
    # writes it, without deriving in sympy here (~2.5 s of CPU)
    payload = cache._shipped_entries()["rcm-human"]["payload"]
    cache._write(cache._path(fresh, "rcm", "human"), cache._key("rcm", "human"), payload)
    assert _entry(fresh, "rcm", "human").is_file()
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{cache.ENV_DIR: str(fresh)})
    env.pop(cache.ENV_DISABLE, None)
    code = ("import sys, analysis, analysis._cli, symbolic, models\n"
            "from analysis.stability import stable_kd_intervals\n"
            "from analysis.margins import margins\n"
            "r = stable_kd_intervals('rcm', 'human')\n"
            "m = margins('rcm', 'human', python_control=False)\n"
            # the programs' task resolution (models.fixtures' interface
            # needs sympy; the paper's tasks do not)
            "from models.fixtures.registry import as_task, is_fixture, task_family\n"
            "assert as_task('path') == 'path' and task_family('rcm') == 'rcm'\n"
            "assert not is_fixture('rcm')\n"
            "print(sorted(m for m in ('sympy', 'control', 'cvxpy', 'matplotlib')"
            " if m in sys.modules), r.intervals[0][1] > 0,"
            " m.checks['fixture_loop_vs_rank_one'] < 1e-9)\n")
    warm = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=300)
    assert warm.returncode == 0, warm.stderr
    assert warm.stdout.split() == ["[]", "True", "True"]


def test_prepare_derives_the_missing_entries_on_a_pool(fresh):
    from concurrent.futures import ProcessPoolExecutor

    pairs = [("path", "perfect"), ("path", "human"), ("path", "perfect")]
    cache.numeric_derivation("path", "human")  # one entry already there
    with ProcessPoolExecutor(2) as pool:
        got = cache.prepare(pairs, pool)
    assert got == {("path", "perfect"): "derived", ("path", "human"): "disk"}
    assert _entry(fresh).is_file()
    assert _reload().source == "disk"  # written by a worker, valid here
    with ProcessPoolExecutor(2) as pool:
        assert set(cache.prepare(pairs, pool).values()) == {"disk"}
    with pytest.raises(ValueError, match="user='robot'"):
        cache.prepare([("path", "robot")], None)


def test_prepare_without_a_pool_or_cache_derives_here(fresh, monkeypatch):
    monkeypatch.setenv(cache.ENV_DISABLE, "1")
    assert cache.prepare([("path", "perfect")]) == {("path", "perfect"): "derived"}
    assert not fresh.exists()
