"""Tests of the generated code shipped for the built-in tasks and users
(symbolic/_shipped.py, symbolic/cache.py "Shipped code of the paper's
models").

References: the sympy derivation itself (symbolic.derive's lambdified
functions, derived afresh here) for the values; the sha256 of
symbolic/derive.py and symbolic/timing.py for the key; entries forged here (the checksum is the
sha256 of the canonical JSON of key and payload, as in tests/test_cache.py)
for stale and damaged copies.
"""

import copy
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symbolic import cache

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def shipped_on(monkeypatch):
    monkeypatch.delenv(cache.ENV_SHIPPED, raising=False)
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    cache.numeric_derivation.cache_clear()
    yield
    cache.numeric_derivation.cache_clear()


def _args(rng, n=64):
    return (rng.uniform(0.1, 10, n), rng.uniform(0, 1, n), rng.uniform(0, 0.99, n),
            rng.uniform(0.1, 5, n), rng.uniform(0.5, 2e3, n), rng.uniform(0, 500, n))


def test_every_built_in_pair_ships_with_a_current_key(shipped_on):
    entries = cache._shipped_entries()
    assert sorted(entries) == sorted(f"{t}-{u}" for t, u in cache.SHIPPED_PAIRS)
    for task, user in cache.SHIPPED_PAIRS:
        # a failure here: symbolic/derive.py or timing.py changed; run
        # python -c "from symbolic.cache import write_shipped; write_shipped()"
        assert entries[f"{task}-{user}"]["key"] == cache._shipped_key(task, user)
        nd = cache.numeric_derivation(task, user)
        assert nd.source == "shipped"


def _forged(entry, edit):
    e = copy.deepcopy(entry)
    edit(e)
    return e


def _resign(e):
    e["sha256"] = cache._checksum(e["key"], e["payload"])


@pytest.mark.parametrize("edit", [
    # stale: another derivation source (checksum valid)
    lambda e: (e["key"].update(derive_sha256="0" * 64), _resign(e)),
    lambda e: (e["key"].update(format=e["key"]["format"] + 1), _resign(e)),
    lambda e: (e["key"].update(user="perfect"), _resign(e)),   # another pair's entry
    # damaged: payload edited, checksum not
    lambda e: e["payload"].update(coefficients=e["payload"]["coefficients"].replace(
        "c*c_tau", "c*c_tau*1.01")),
    lambda e: e.update(sha256="0" * 64),
    # valid checksum over code with a global numpy does not define
    lambda e: (e["payload"].update(coefficients="def _lambdifygenerated(c, c_tau, k_d, "
                                   "F, s, K_h):\n    return [0, os.getpid(), 0]\n"),
               _resign(e)),
    lambda e: e.pop("payload"),
], ids=["derivation", "format", "pair", "payload", "checksum", "globals", "truncated"])
def test_stale_or_damaged_shipped_copy_is_never_used(shipped_on, monkeypatch, edit):
    good = cache._shipped_entries()["path-human"]
    assert cache._from_shipped("path", "human") is not None
    bad = _forged(good, edit)
    monkeypatch.setattr(cache, "_shipped_entries", lambda: {"path-human": bad})
    assert cache._from_shipped("path", "human") is None


@pytest.mark.parametrize("var, value", [(cache.ENV_SHIPPED, "0"), (cache.ENV_DISABLE, "1")])
def test_shipped_copy_can_be_ignored(shipped_on, monkeypatch, var, value):
    monkeypatch.setenv(var, value)
    assert cache._from_shipped("rcm", "perfect") is None


def test_empty_cache_process_needs_no_sympy(tmp_path):
    # a first run on a new machine: an empty cache folder, the paper's
    # models; no sympy import, nothing derived or written
    folder = tmp_path / "c"
    env = dict(os.environ, PYTHONPATH=str(ROOT), **{cache.ENV_DIR: str(folder)})
    for k in (cache.ENV_DISABLE, cache.ENV_SHIPPED):
        env.pop(k, None)
    code = ("import sys\n"
            "from analysis.stability import stable_kd_intervals\n"
            "from analysis.margins import margins\n"
            "r = stable_kd_intervals('path', 'perfect')\n"
            "m = margins('rcm', 'perfect', python_control=False)\n"
            # the gate's loading of the paper's designs (check_margins.py)
            "from analysis.gate import load_designs\n"
            "assert len(load_designs(%r).designs) > 0\n"
            # whether the error frame turns (certify_box, the tick model, c
            # and force scans ask) and the tick model's family of the cone
            "from symbolic.plants import _moving_frame\n"
            "from analysis.tick_model import tick_family\n"
            "assert [_moving_frame(t, u) for t in ('path', 'rcm') for u in\n"
            "        ('perfect', 'human')] == [False, False, True, True]\n"
            "tick_family('rcm', 'human', k_d=0.3, box={'c_tau': (0.2, 0.4)})\n"
            "print('sympy' in sys.modules, repr(r.intervals[0][1]), repr(m.gain_margin))\n"
            % str(ROOT / "designs" / "paper.toml"))
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    sympy_loaded, kd_star, gm = run.stdout.split()
    assert sympy_loaded == "False" and not folder.exists()
    # closed forms (designs/paper.toml): the path's autonomous loop z^3 - z^2
    # + 9 T a z + T a is stable for T a < sqrt(26) - 5 (Jury), a = c (1 -
    # c_tau) F s g, g = k_d / (1 - k_d); the cone's z^2 - z + T a kappa(1)
    # for T a kappa(1) < 1, a factor 300 / kappa(1) = 300.004 at the paper's
    # design (kappa(1) = 1 - 1.3e-5)
    from models.params import paper_design

    d = paper_design("path", "perfect")
    g = (26 ** 0.5 - 5) / (d["servo_period"] * d["c"] * (1 - d["c_tau"]) * d["force"]
                           * d["error_scale"])
    assert abs(float(kd_star) - g / (1 + g)) <= 1e-9
    assert abs(float(gm) - 300.004) <= 1e-3


@pytest.mark.parametrize("task", ["path", "rcm"])
@pytest.mark.parametrize("user", ["perfect", "human"])
def test_moving_frame_of_the_paper_tasks_is_the_sympy_rotating_frame(task, user):
    # symbolic.plants._moving_frame reads the shipped derivation (its
    # rotation factor is None exactly when the frame does not turn); the
    # reference is the sympy derivation itself
    from symbolic.derive import rotating_frame
    from symbolic.plants import _moving_frame

    assert _moving_frame(task, user) is bool(rotating_frame(task, user).rotates)
    assert _moving_frame(task, user) is (task == "rcm")  # the paper: the cone turns


@pytest.mark.slow  # the sympy derivation of the four built-in pairs: ~5 s CPU
def test_shipped_code_is_the_sympy_derivation(shipped_on, tmp_path, monkeypatch):
    from symbolic.derive import linearise, numeric_coefficients, numeric_rotation_factor

    # write_shipped from the installed sympy, into a scratch file
    path = cache.write_shipped(tmp_path / "_shipped_new.py")
    spec = importlib.util.spec_from_file_location("_shipped_new", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rng = np.random.default_rng(3)
    for task, user in cache.SHIPPED_PAIRS:
        name = f"{task}-{user}"
        assert mod.ENTRIES[name]["key"] == cache._shipped_key(task, user)
        ref_c = numeric_coefficients(task, user)
        ref_r = numeric_rotation_factor(task, user)
        for entries in (cache._shipped_entries(), mod.ENTRIES):
            got = cache._parse_entry(entries[name], cache._shipped_key(task, user))
            assert got is not None, name
            coeff, rot, zero = got
            assert zero == bool(linearise(task, user).beta_e == 0)
            a = _args(rng)
            for x, y in zip(coeff(*a), ref_c(*a)):
                np.testing.assert_allclose(np.broadcast_to(x, (64,)),
                                           np.broadcast_to(y, (64,)), rtol=1e-14,
                                           atol=0, err_msg=name)
            assert (rot is None) == (ref_r is None)
            if rot is not None:
                b = a + (rng.uniform(1e-4, 1e-2, 64), rng.uniform(0, 5, 64))
                np.testing.assert_allclose(rot(*b), ref_r(*b), rtol=1e-14, atol=0,
                                           err_msg=name)
