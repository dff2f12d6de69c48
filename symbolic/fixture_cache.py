r"""On-disk cache of fixture derivations (issue 14).

The sympy derivation of a fixture (:mod:`symbolic.fixture_derive`: the
linearisation, the decoupling check, the per-tick factors of a moving
reference, ``lambdify``) takes from a fraction of a second (a line) to many
seconds (a tube about a helix with the operator: about 6 s of sympy on an
idle machine, 13-36 s under load), and every new process repeated it.  The
paper's two tasks have the disk cache of :mod:`symbolic.cache`; this module
keeps the fixtures' derivations in the same folder, by the same rules:

* **location**: :func:`symbolic.cache.cache_dir` (``$VFSTAB_CACHE_DIR``, the
  platform's user cache folder; ``VFSTAB_NO_CACHE=1`` turns it off);
* **what is stored**: the source that ``sympy.lambdify`` generated for each
  function of a derivation, and its plain values (booleans, the names of the
  terms, the refusal of a coupled fixture); a later process compiles that
  source against numpy (:func:`symbolic.cache._compile`, the names checked),
  so its functions are the lambdified ones and their results bitwise those of
  the uncached derivation (tested);
* **key**: the fixture's *structure*, not its name or class: the sha256 of
  the ``sympy.srepr`` of its expressions (``D``, ``u``, ``push``, ``N``, the
  closed-form error, the reference and what it is compared with, the
  parameters), of its pose ``pose(sigma, e)`` at symbolic arguments (a
  subclass's own :meth:`~models.fixtures.Fixture.pose` is in it), of ``m``,
  ``n``, ``sigma0`` and ``sigma_rate``; with the user, the item (which
  function of the derivation) and its keywords (``sigma``, ``term``,
  ``sigma_rate``), the sha256 of the derivation's source files
  (:data:`_SOURCES` and those of :func:`symbolic.cache._static_key`), the
  entry format, and the vfstab and sympy versions.  A user's own fixture
  (``"module:attribute"``) is keyed the same way: a changed expression is
  another key, so it is derived again (tested);
* **trust**: an entry is used only when its stored key equals the current
  one and the sha256 of its content matches the checksum beside it; a
  corrupt, truncated, stale or uncompilable entry is derived again and
  rewritten, never trusted;
* **writes** are atomic (a temporary file in the folder, then
  ``os.replace``), so concurrent processes read a whole entry or none, and
  concurrent writers of one key write the same content.

A fixture whose structure cannot be keyed (its ``pose`` does not take
symbolic arguments, an expression that is not sympy) is derived in every
process, as before; so is a derivation whose generated code does not compile
in the numpy namespace.  Within a process the derivations are held on the
fixture instance (freed with it).

The file of an entry is ``fixture-<sha256 of structure, user, item and
keywords>.json`` (the versions and sources are in the key inside it: a stale
entry is overwritten, not kept beside the current one).
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

__all__ = ["structure_key", "cached_derivation", "DERIVATIONS", "PREFIX"]

#: Files of the fixture derivation whose sha256 is in every key (beside
#: ``symbolic/derive.py`` and ``symbolic/timing.py`` of
#: :func:`symbolic.cache._static_key`).
_SOURCES = ("fixture_derive.py", "fixture_plants.py", "fixture_mimo.py",
            "fixture_cache.py", "../models/fixtures/base.py")
#: File-name prefix of the entries (``symbolic.cache.clear_cache`` removes them).
PREFIX = "fixture-"
_FORMAT = 1
#: Derivations done in sympy by this process, by item (a test's counter:
#: a process that reads every entry from the disk adds nothing).
DERIVATIONS = {}
_UNKEYED = "unkeyed"


@functools.lru_cache(maxsize=None)
def _sources_sha256():
    here = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for name in _SOURCES:
        try:
            h.update((here / name).resolve().read_bytes())
        except OSError:  # an installation without the file: its absence is keyed
            h.update(f"missing {name}".encode())
    return h.hexdigest()


def structure_key(fixture):
    """The sha256 (hex) of a fixture's structure (module docstring), or None
    when it cannot be formed.

    Cached on the instance (``fixture.__dict__``).

    Examples
    --------
    >>> from models.fixtures import Circle
    >>> structure_key(Circle(0.02)) == structure_key(Circle(0.02))
    True
    >>> structure_key(Circle(0.02)) == structure_key(Circle(0.03))
    False
    """
    got = fixture.__dict__.get("_vfstab_structure")
    if got is not None:
        return None if got == _UNKEYED else got
    try:
        import sympy as sp

        m = int(fixture.m)
        sig = sp.Symbol("sigma", real=True)
        e = sp.Matrix(sp.symbols(f"e0:{m}", real=True))
        parts = [f"m={m}", f"n={int(fixture.n)}",
                 "sigma0=" + repr(float(fixture.sigma0)),
                 "sigma_rate=" + (repr(None) if fixture.sigma_rate is None
                                  else sp.srepr(sp.sympify(fixture.sigma_rate))),
                 "params=" + sp.srepr(tuple(fixture.params))]
        for name in ("D_expr", "u_expr", "push_expr", "N_expr", "error_expr",
                     "reference", "measured"):
            val = getattr(fixture, name, None)
            parts.append(f"{name}=" + ("None" if val is None else sp.srepr(sp.Matrix(val))))
        try:
            pose = fixture.pose(sig, e)
        except NotImplementedError:
            pose = None
        if pose is not None:
            p, z, prm = pose
            pose = (sp.Matrix(p), sp.Matrix(z), tuple(sp.sympify(x) for x in prm))
        parts.append("pose=" + sp.srepr(pose))
        text = "\n".join(parts)
        if "<" in text or " at 0x" in text:  # an object without a sympy form
            raise ValueError("not a sympy structure")
        got = hashlib.sha256(text.encode()).hexdigest()
    except Exception:  # noqa: BLE001 - any failure: not keyed (derived every time)
        got = _UNKEYED
    fixture.__dict__["_vfstab_structure"] = got
    return None if got == _UNKEYED else got


def _key(skey, user, item, options):
    from .cache import _static_key

    return dict(_static_key(), format=_FORMAT, fixture_sources_sha256=_sources_sha256(),
                structure=skey, user=user, item=item, options=options)


def _path(folder, skey, user, item, options):
    name = json.dumps([skey, user, item, options], sort_keys=True)
    return folder / f"{PREFIX}{hashlib.sha256(name.encode()).hexdigest()[:40]}.json"


def _read(path, key):
    """``(functions, values)`` of a valid entry, or None."""
    from .cache import _checksum, _compile

    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
        if entry.get("key") != key or \
                entry.get("sha256") != _checksum(entry["key"], entry["payload"]):
            return None
        p = entry["payload"]
        fns = {}
        for name, stored in p["functions"].items():
            if stored is None:
                fns[name] = None
                continue
            source, fname = stored
            fn = _compile(source, fname)
            if fn is None:
                return None
            fns[name] = fn
        if not isinstance(p["values"], dict):
            return None
        return fns, p["values"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError, SyntaxError):
        return None


def cached_derivation(fixture, user, item, build, **options):
    """One item of a fixture's derivation, from memory, the disk or ``build``.

    Parameters
    ----------
    fixture : models.fixtures.Fixture
    user : str
    item : str
        Which derivation (part of the key).
    build : callable
        ``build() -> (functions, values)``: a dict of lambdified functions
        (or None) and a dict of JSON values; called only when neither the
        instance nor the disk holds a valid entry.
    **options
        Keywords of the derivation (JSON values; part of the key).

    Returns
    -------
    functions, values : dict, dict
    source : {"memory", "disk", "derived"}
    """
    memo = fixture.__dict__.setdefault("_vfstab_disk", {})
    mkey = (user, item, json.dumps(options, sort_keys=True))
    got = memo.get(mkey)
    if got is not None:
        return got[0], got[1], "memory"
    from .cache import _portable, _write, cache_dir

    skey = structure_key(fixture)
    folder = cache_dir() if skey is not None else None
    if folder is not None:
        key = _key(skey, user, item, options)
        path = _path(folder, skey, user, item, options)
        read = _read(path, key)
        if read is not None:
            memo[mkey] = read
            return read[0], read[1], "disk"
    DERIVATIONS[item] = DERIVATIONS.get(item, 0) + 1
    fns, values = build()
    memo[mkey] = (fns, values)
    if folder is not None:
        stored = {}
        for name, fn in fns.items():
            if fn is None:
                stored[name] = None
                continue
            port = _portable(fn)
            if port is None:  # generated code that does not recompile: not stored
                return fns, values, "derived"
            stored[name] = list(port)
        try:
            json.dumps(values)
        except (TypeError, ValueError):
            return fns, values, "derived"
        _write(path, key, dict(functions=stored, values=values))
    return fns, values, "derived"
