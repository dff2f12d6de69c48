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

Shipped derivations of the built-in fixtures
--------------------------------------------
The package ships the entries of the built-in fixtures' default instances
(:data:`SHIPPED_FIXTURES` with their default parameters, both users: the
derivations :func:`write_shipped` asks for, those an analysis of the default
fixture asks for) in ``symbolic/_fixture_shipped.py``, as
``symbolic/_shipped.py`` ships the paper's tasks (:mod:`symbolic.cache`,
"Shipped code of the paper's models"), so that a first analysis of
``"sphere"`` or ``"tube"`` on a new machine runs no sympy derivation (the
sphere's rotation factor alone is 3.4 s of CPU, the tube's tick matrices
with the operator 2.0 s).  A shipped entry is looked up by the name of its
cache file and has the key of a cache entry without the two versions (the
fixture's structure, the user, the item and its keywords, the entry format,
and the sha256 of the derivation's sources, :data:`_SOURCES` and
``symbolic/derive.py``, ``symbolic/timing.py``) and the same checksum; it is
used only when that key equals the current one, so that a change of the
derivation code, or of a built-in's expressions, leaves it unused (the
fixture is derived, or read from the cache, as before).  The versions are
not in its key for the reason :mod:`symbolic.cache` gives (the file travels
with the package; its code is plain numpy arithmetic); tests/
test_fixture_shipped.py checks that every entry is current and that
entries re-derive to the same generated source.  ``VFSTAB_SHIPPED=0``, or
``VFSTAB_NO_CACHE=1``, ignores it.  After a change of the derivation::

    python -c "from symbolic.fixture_cache import write_shipped; write_shipped()"
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
from pathlib import Path

__all__ = ["structure_key", "cached_derivation", "write_shipped", "DERIVATIONS", "PREFIX",
           "SHIPPED_FIXTURES"]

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
#: The built-in fixtures (names of :mod:`models.fixtures.registry`, default
#: parameters) whose default derivations ship in ``symbolic/_fixture_shipped.py``.
SHIPPED_FIXTURES = ("line", "plane", "circle", "sphere", "point", "helix", "cone", "sine")
# while write_shipped() derives: file name -> (key, payload) of each derivation
_RECORD = None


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


def _name(skey, user, item, options):
    """The name of an entry's file without ``.json`` (the name of a shipped
    entry)."""
    name = json.dumps([skey, user, item, options], sort_keys=True)
    return f"{PREFIX}{hashlib.sha256(name.encode()).hexdigest()[:40]}"


def _path(folder, skey, user, item, options):
    return folder / f"{_name(skey, user, item, options)}.json"


def _read(path, key):
    """``(functions, values)`` of a valid entry, or None."""
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return _parse_entry(entry, key)


def _parse_entry(entry, key):
    """:func:`_read` of a decoded entry (a dict)."""
    from .cache import _checksum, _compile

    try:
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
    source : {"memory", "shipped", "disk", "derived"}
    """
    memo = fixture.__dict__.setdefault("_vfstab_disk", {})
    mkey = (user, item, json.dumps(options, sort_keys=True))
    got = memo.get(mkey)
    if got is not None:
        return got[0], got[1], "memory"
    from .cache import _shipped_wanted, _write, cache_dir

    skey = structure_key(fixture)
    folder = cache_dir() if skey is not None else None
    if skey is not None:
        key = _key(skey, user, item, options)
        name = _name(skey, user, item, options)
    recording = _RECORD is not None
    if skey is not None and not recording and _shipped_wanted():
        read = _from_shipped(name, key)
        if read is not None:
            memo[mkey] = read
            return read[0], read[1], "shipped"
    if folder is not None and not recording:
        path = _path(folder, skey, user, item, options)
        read = _read(path, key)
        if read is not None:
            memo[mkey] = read
            return read[0], read[1], "disk"
    DERIVATIONS[item] = DERIVATIONS.get(item, 0) + 1
    fns, values = build()
    memo[mkey] = (fns, values)
    if skey is None or (folder is None and not recording):
        return fns, values, "derived"
    payload = _payload(fns, values)
    if payload is None:
        return fns, values, "derived"
    if recording:
        _RECORD[name] = (key, payload)
    if folder is not None:
        _write(_path(folder, skey, user, item, options), key, payload)
    return fns, values, "derived"


def _payload(fns, values):
    """The stored form of a derivation (the generated source of each
    function and the values), or None when a function's generated code does
    not recompile or a value is not JSON."""
    from .cache import _portable

    stored = {}
    for name, fn in fns.items():
        if fn is None:
            stored[name] = None
            continue
        port = _portable(fn)
        if port is None:  # generated code that does not recompile: not stored
            return None
        stored[name] = list(port)
    try:
        json.dumps(values)
    except (TypeError, ValueError):
        return None
    return dict(functions=stored, values=values)


# --------------------------------------------------------------------------
# shipped derivations of the built-in fixtures (module docstring)
# --------------------------------------------------------------------------
def _shipped_key(key):
    """A cache entry's key without the package's and sympy's versions."""
    return {k: v for k, v in key.items() if k not in ("vfstab", "sympy")}


@functools.lru_cache(maxsize=None)
def _shipped_entries():
    from .cache import _module_entries

    return _module_entries("_fixture_shipped")


def _from_shipped(name, key):
    """The compiled ``(functions, values)`` of the shipped entry ``name``
    when its key is ``key`` without the versions, else None (none, stale or
    damaged)."""
    entry = _shipped_entries().get(name)
    if not isinstance(entry, dict):
        return None
    got = _parse_entry(entry, _shipped_key(key))
    # the values a copy of the module's (a caller may keep or change them)
    return None if got is None else (got[0], copy.deepcopy(got[1]))


def _default_derivations(fixture, user):
    """Ask for the derivations of an analysis of ``fixture`` (default
    arguments): the decoupled coefficients, the matrix coefficients, the
    tick matrices and, with one error coordinate, the rotation factors of
    the fixture's term (and the human's).  A derivation that the fixture
    refuses (ValueError: a coupled fixture, ``m > 1``) is left out."""
    from .fixture_derive import (decoupled_derivation, fixture_rotation_factor,
                                 fixture_tick_matrices)
    from .fixture_mimo import matrix_coefficients

    calls = [lambda: decoupled_derivation(fixture, user),
             lambda: matrix_coefficients(fixture, user),
             lambda: fixture_tick_matrices(fixture, user)]
    if fixture.m == 1:
        calls += [lambda t=t: fixture_rotation_factor(fixture, user, term=t)
                  for t in (("m", "h") if user == "human" else ("m",))]
    for call in calls:
        try:
            call()
        except ValueError:
            pass


def write_shipped(path=None):
    """Derive the default derivations of :data:`SHIPPED_FIXTURES` (default
    parameters, both users) in sympy and write them to
    ``symbolic/_fixture_shipped.py`` (or ``path``), atomically.

    Run after any change of the fixture derivation or of a built-in
    fixture's expressions (tests/test_fixture_shipped.py fails on a stale
    copy, which is never used).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from models.fixtures.registry import _builtin

    from .cache import _checksum, _version, _write_text

    global _RECORD
    path = Path(__file__).with_name("_fixture_shipped.py") if path is None else Path(path)
    recorded = _RECORD = {}
    try:
        for fname in SHIPPED_FIXTURES:
            for user in ("perfect", "human"):
                _default_derivations(_builtin(fname, {}), user)  # a fresh instance
    finally:
        _RECORD = None
    entries = {}
    for name, (key, payload) in recorded.items():
        skey = _shipped_key(key)
        entries[name] = dict(key=skey, payload=payload, sha256=_checksum(skey, payload))
    text = ('"""The generated numeric code of the built-in fixtures\' default derivations\n'
            '(symbolic/fixture_cache.py, "Shipped derivations of the built-in fixtures");\n'
            'written by symbolic.fixture_cache.write_shipped() from the sympy derivation\n'
            f'(sympy {_version("sympy")}).  Do not edit: a change of the fixture derivation\n'
            'or of a built-in fixture makes its entries stale (unused) until it is written\n'
            'again."""\n\n'
            "ENTRIES = {\n"
            + "".join(f"    {n!r}: {entries[n]!r},\n" for n in sorted(entries))
            + "}\n")
    _write_text(path, text)
    _shipped_entries.cache_clear()
    return path
