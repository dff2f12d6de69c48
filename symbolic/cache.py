r"""Persistent on-disk cache of the numeric derivation.

The sympy derivation of :mod:`symbolic.derive` (linearisation, rotating
error frame, ``lambdify``) takes seconds per task and user, and every new
process repeated it.  :func:`numeric_derivation` keeps what the numeric code
needs - the source that ``sympy.lambdify`` generated for the coefficients
``(beta_e, beta_m, beta_h)`` (:func:`symbolic.derive.numeric_coefficients`)
and for the rotation factor ``kappa`` (:func:`symbolic.derive.
numeric_rotation_factor`), and whether ``beta_e`` vanishes identically - in
one file per ``(task, user)``, and a later process compiles that source
instead of importing sympy.  The compiled functions are the lambdified
ones: the same Python source, run against the same numpy functions (checked
when the entry is written and when it is read), so their results are
bitwise those of the uncached derivation (tested).

Key and trust
-------------
An entry stores its key: the format number, the task and user, the sha256
of the derivation's source (``symbolic/derive.py`` and ``symbolic/timing.py``,
the model structure),
the package version (``importlib.metadata``; ``None`` when vfstab runs from
a source tree) and sympy's version (its metadata, without importing it).
It is used only when the stored key equals the current one and the sha256
of its content matches the checksum stored beside it; a corrupt, truncated,
stale or unreadable entry is derived again and rewritten, never trusted.
Writes go to a temporary file in the cache folder, then ``os.replace``
(atomic on POSIX and Windows), so concurrent processes read a whole entry or
none, and concurrent writers of one key write the same content.  The
checksum guards against damage, not against an attacker: the stored source
is compiled and run, so, as Python's own bytecode cache, the folder must be
writable by its user only (entries are created with mode 0600).

Shipped code of the paper's models
----------------------------------
The package ships the generated source of the four built-in pairs (the
paper's two tasks, both users) in ``symbolic/_shipped.py``, written by
:func:`write_shipped` from the sympy derivation, so that a first run on a
new machine (an empty cache) needs no sympy at all (``check_margins.py
designs/paper.toml``: 6.1 s CPU with an empty cache before, the cached
figure after).  A shipped entry has the key of a cache entry without the
two versions - the format, the task and user, and the sha256 of
``symbolic/derive.py`` and ``symbolic/timing.py`` - and the same checksum; it is used only when that
key equals the current one (a copy left behind by a change of the
derivation is never used: the pair is derived, or read from the cache, as
before) and its code compiles against the same numpy names.  The versions
are not part of its key because the shipped file is part of the package (it
travels with its version) and its code is plain numpy arithmetic: which
sympy wrote it does not change what it computes, and tests/test_shipped.py
checks it against the installed sympy's derivation (values to 1e-14, the
key against the two sources).  ``VFSTAB_SHIPPED=0``, or ``VFSTAB_NO_CACHE=1``,
ignores it.

Location
--------
``$VFSTAB_CACHE_DIR`` when set; otherwise the platform's user cache folder:
``$XDG_CACHE_HOME/vfstab`` or ``~/.cache/vfstab`` (Linux and other POSIX),
``~/Library/Caches/vfstab`` (macOS), ``%LOCALAPPDATA%\vfstab\Cache``
(Windows).  ``VFSTAB_NO_CACHE=1`` disables the cache (every process derives
again); an unwritable folder only disables writing.
"""

from __future__ import annotations

import builtins
import functools
import hashlib
import json
import os
import pprint
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["NumericDerivation", "numeric_derivation", "prepare", "cache_dir",
           "clear_cache", "write_shipped", "ENV_DIR", "ENV_DISABLE", "ENV_SHIPPED"]

#: Environment variable that overrides the cache folder.
ENV_DIR = "VFSTAB_CACHE_DIR"
#: Environment variable that disables the cache when set to a value other
#: than ``""`` or ``"0"``.
ENV_DISABLE = "VFSTAB_NO_CACHE"
#: Environment variable: ``0`` ignores the shipped code of the built-in pairs.
ENV_SHIPPED = "VFSTAB_SHIPPED"
#: The built-in pairs whose generated code ships with the package.
SHIPPED_PAIRS = (("path", "perfect"), ("path", "human"), ("rcm", "perfect"),
                 ("rcm", "human"))
#: Entry layout version (part of the key).
_FORMAT = 1
_PREFIX = "derivation-"


@dataclass(frozen=True)
class NumericDerivation:
    """The numeric part of the derivation of one task and user.

    Attributes
    ----------
    task, user : str
    coefficients : callable
        ``f(c, c_tau, k_d, force, error_scale, human_gain) -> (beta_e,
        beta_m, beta_h)`` (:func:`symbolic.derive.numeric_coefficients`).
    rotation : callable or None
        ``f(c, c_tau, k_d, force, error_scale, human_gain, T, age) ->
        kappa`` or ``None`` when the factors are identically 1
        (:func:`symbolic.derive.numeric_rotation_factor`).
    beta_e_zero : bool
        ``linearise(task, user).beta_e == 0``.
    source : {"shipped", "disk", "derived"}
        Where this process got it: derived in sympy (``"derived"``),
        compiled from a cache entry (``"disk"``) or from the code shipped
        with the package (``"shipped"``).
    """

    task: str
    user: str
    coefficients: object
    rotation: object
    beta_e_zero: bool
    source: str


def cache_dir():
    """The cache folder, or ``None`` when the cache is disabled.

    Returns
    -------
    pathlib.Path or None
        ``$VFSTAB_CACHE_DIR``, else the platform's user cache folder (see
        the module docstring); ``None`` when ``VFSTAB_NO_CACHE`` is set.
    """
    if os.environ.get(ENV_DISABLE, "") not in ("", "0"):
        return None
    override = os.environ.get(ENV_DIR, "")
    if override:
        return Path(override).expanduser()
    home = Path.home()
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(home / "AppData" / "Local")
        return Path(base) / "vfstab" / "Cache"
    if sys.platform == "darwin":
        return home / "Library" / "Caches" / "vfstab"
    base = os.environ.get("XDG_CACHE_HOME", "")
    # XDG: a relative value is invalid and ignored
    base = Path(base) if base and os.path.isabs(base) else home / ".cache"
    return base / "vfstab"


def clear_cache():
    """Remove this module's entries and those of the fixture derivations
    (:mod:`symbolic.fixture_cache`) from the cache folder (other files are
    left alone) and forget the paper's derivations held in memory.

    Returns
    -------
    int
        The number of files removed.
    """
    numeric_derivation.cache_clear()
    folder = cache_dir()
    n = 0
    if folder is None or not folder.is_dir():
        return n
    for p in [*folder.glob(f"{_PREFIX}*"), *folder.glob("fixture-*.json")]:
        try:
            p.unlink()
            n += 1
        except OSError:
            pass
    return n


# --------------------------------------------------------------------------
# key
# --------------------------------------------------------------------------
def _version(dist):
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


#: The derivation's source files, hashed into every key: ``derive.py`` and
#: the timing structure it is built on (``timing.py``, its only import).
_DERIVATION_SOURCES = ("derive.py", "timing.py")


@functools.lru_cache(maxsize=None)
def _static_key():
    here = Path(__file__)
    src = b"".join(here.with_name(name).read_bytes() for name in _DERIVATION_SOURCES)
    return dict(format=_FORMAT, derive_sha256=hashlib.sha256(src).hexdigest(),
                vfstab=_version("vfstab"), sympy=_version("sympy"))


def _key(task, user):
    return dict(_static_key(), task=task, user=user)


def _checksum(key, payload):
    blob = json.dumps([key, payload], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


# --------------------------------------------------------------------------
# generated code: the lambdified source and its numpy namespace
# --------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _namespace():
    """The globals a lambdified function of ``modules="numpy"`` sees
    (``from numpy import *``, and ``I``), but for the names of
    ``numpy.__all__`` that numpy imports on first use (its submodules
    ``char``, ``f2py``, ``testing``, ``random``, ...: ~0.1 s of imports in
    every process, f2py's alone 40-80 ms) unless already imported:
    :func:`_with_lazy` adds those a function names.  Each name a stored
    function uses is checked against the lambdified function's own globals
    when stored."""
    import numpy

    loaded = vars(numpy)
    ns = {k: loaded[k] for k in numpy.__all__ if k in loaded}
    ns.update(numpy=numpy, I=1j)
    return ns


def _with_lazy(ns, names):
    """``ns`` (a copy of :func:`_namespace`) with the lazily imported names
    of ``numpy.__all__`` among ``names`` added (imported now), so that every
    name resolves as it would in ``from numpy import *``."""
    import numpy

    for k in set(names) - set(ns):
        if k in numpy.__all__ and hasattr(numpy, k):
            ns[k] = getattr(numpy, k)
    return ns


def _global_names(code):
    names = set(code.co_names)
    for c in code.co_consts:
        if hasattr(c, "co_names"):
            names |= _global_names(c)
    return names


def _compile(source, name):
    """Compile one stored function; ``None`` when its source does not
    define ``name`` or uses a global the namespace lacks."""
    code = compile(source, f"<vfstab cache: {name}>", "exec")
    ns = _with_lazy(dict(_namespace()), _global_names(code))
    exec(code, ns)
    fn = ns.get(name)
    if not callable(fn):
        return None
    if not _global_names(fn.__code__) <= set(ns) | set(dir(builtins)):
        return None
    return fn


def _portable(fn):
    """``(source, name)`` of a lambdified function when recompiling that
    source in :func:`_namespace` gives the same globals; else ``None``."""
    import inspect

    try:
        source = inspect.getsource(fn)
    except (OSError, TypeError):
        return None
    names = _global_names(fn.__code__)
    ns = _with_lazy(dict(_namespace()), names)
    for g in names:
        if g in fn.__globals__:
            if fn.__globals__[g] is not ns.get(g, object()):
                return None
        elif g in ns or not hasattr(builtins, g):
            return None  # resolved differently (or not at all) once stored
    return source, fn.__name__


# --------------------------------------------------------------------------
# entries
# --------------------------------------------------------------------------
def _path(folder, task, user):
    return folder / f"{_PREFIX}{task}-{user}.json"


def _read(path, key):
    """The compiled :class:`NumericDerivation` parts of a valid entry, or
    ``None`` (missing, unreadable, corrupt, stale or not compilable)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, ValueError):
        return None
    return _parse(text, key)


def _parse(text, key):
    """:func:`_read` of an entry's text."""
    try:
        return _parse_entry(json.loads(text), key)
    except ValueError:
        return None


def _parse_entry(entry, key):
    """:func:`_parse` of a decoded entry (a dict)."""
    try:
        if entry.get("key") != key or \
                entry.get("sha256") != _checksum(entry["key"], entry["payload"]):
            return None
        p = entry["payload"]
        coeff = _compile(p["coefficients"], p["coefficients_name"])
        rot = None
        if p["rotation"] is not None:
            rot = _compile(p["rotation"], p["rotation_name"])
            if rot is None:
                return None
        if coeff is None or not isinstance(p["beta_e_zero"], bool):
            return None
        return coeff, rot, p["beta_e_zero"]
    except (OSError, ValueError, KeyError, TypeError, AttributeError,
            SyntaxError):
        return None


def _write(path, key, payload):
    """Write an entry atomically (temporary file, then ``os.replace``);
    failures (read-only folder, full disk) leave the cache as it was."""
    entry = dict(key=key, payload=payload, sha256=_checksum(key, payload))
    text = json.dumps(entry, sort_keys=True, indent=1)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                   dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def _derive(task, user):
    """The derivation in sympy; returns the functions, ``beta_e == 0`` and
    the payload to store (``None`` when the generated code is not
    portable)."""
    from .derive import linearise, numeric_coefficients, numeric_rotation_factor

    coeff = numeric_coefficients(task, user)
    rot = numeric_rotation_factor(task, user)
    zero = bool(linearise(task, user).beta_e == 0)
    pc = _portable(coeff)
    pr = None if rot is None else _portable(rot)
    if pc is None or (rot is not None and pr is None):
        return coeff, rot, zero, None
    payload = dict(coefficients=pc[0], coefficients_name=pc[1],
                   rotation=None if pr is None else pr[0],
                   rotation_name=None if pr is None else pr[1],
                   beta_e_zero=zero)
    return coeff, rot, zero, payload


def _shipped_key(task, user):
    k = _static_key()
    return dict(format=k["format"], derive_sha256=k["derive_sha256"], task=task,
                user=user)


def _shipped_wanted():
    return os.environ.get(ENV_SHIPPED, "") != "0" and \
        os.environ.get(ENV_DISABLE, "") in ("", "0")


def _module_entries(name):
    """A copy of the ``ENTRIES`` dict of the shipped module ``symbolic.<name>``
    (``_shipped`` here, ``_fixture_shipped`` for :mod:`symbolic.fixture_cache`);
    ``{}`` for a source tree without the module or a module without the dict."""
    import importlib

    try:
        mod = importlib.import_module(f"{__package__}.{name}")
    except ImportError:
        return {}
    entries = getattr(mod, "ENTRIES", None)
    return dict(entries) if isinstance(entries, dict) else {}


@functools.lru_cache(maxsize=None)
def _shipped_entries():
    return _module_entries("_shipped")


def _from_shipped(task, user):
    """The compiled parts of the shipped entry of ``(task, user)``, or
    ``None`` (none, ignored, stale or damaged)."""
    if not _shipped_wanted():
        return None
    entry = _shipped_entries().get(f"{task}-{user}")
    if not isinstance(entry, dict):
        return None
    return _parse_entry(entry, _shipped_key(task, user))


def write_shipped(path=None):
    """Derive the built-in pairs in sympy and write their generated code to
    ``symbolic/_shipped.py`` (or ``path``), atomically.

    Run after any change of :mod:`symbolic.derive` (tests/test_shipped.py
    fails on a stale copy, which is never used)::

        python -c "from symbolic.cache import write_shipped; write_shipped()"

    Returns
    -------
    pathlib.Path
        The file written.
    """
    path = Path(__file__).with_name("_shipped.py") if path is None else Path(path)
    entries = {}
    for task, user in SHIPPED_PAIRS:
        payload = _derive(task, user)[3]
        if payload is None:
            raise RuntimeError(f"the generated code of {task}/{user} is not portable")
        key = _shipped_key(task, user)
        entries[f"{task}-{user}"] = dict(key=key, payload=payload,
                                         sha256=_checksum(key, payload))
    text = ('"""The generated numeric code of the built-in tasks and users\n'
            '(symbolic/cache.py, "Shipped code of the paper\'s models"); written by\n'
            'symbolic.cache.write_shipped() from the sympy derivation (sympy '
            f'{_version("sympy")}).\nDo not edit: a change of symbolic/derive.py or '
            'symbolic/timing.py makes it\nstale (unused) until it is written again."""\n\n'
            f"ENTRIES = {pprint.pformat(entries, width=88, sort_dicts=True)}\n")
    _write_text(path, text)
    _shipped_entries.cache_clear()
    return path


def _write_text(path, text):
    """Write ``text`` to ``path`` (a ``pathlib.Path``) atomically: a temporary
    file beside it (mode 0644), then ``os.replace``; on any failure the
    temporary file is removed and the error raised (the shipped-code
    writers: a reader never sees a partial module)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _check_names(task, user):
    """symbolic.derive's checks and messages, without importing sympy."""
    if task not in ("path", "rcm"):
        raise ValueError(f"task={task!r} is not one of ('rcm', 'path')")
    if user not in ("perfect", "human"):
        raise ValueError(f"user={user!r} is not one of ('perfect', 'human')")


@functools.lru_cache(maxsize=None)
def numeric_derivation(task, user):
    """The numeric derivation of ``(task, user)``: the code shipped with the
    package when its key is current, else the on-disk cache's entry when it
    holds a valid one, else derived in sympy (and stored).

    Cached in memory per process as well.

    Parameters
    ----------
    task : {"path", "rcm"}
    user : {"perfect", "human"}

    Returns
    -------
    NumericDerivation

    Examples
    --------
    >>> nd = numeric_derivation("path", "perfect")
    >>> [float(b) for b in nd.coefficients(0.004, 0.3, 0.5, 2.0, 1.0, 0.0)]
    [0.0, -0.0056, 0.0]
    >>> nd.rotation is None, nd.beta_e_zero
    (True, True)
    """
    _check_names(task, user)  # before a file name is formed from them
    got = _from_shipped(task, user)
    if got is not None:
        return NumericDerivation(task, user, *got, source="shipped")
    folder = cache_dir()
    key = _key(task, user)
    if folder is not None:
        got = _read(_path(folder, task, user), key)
        if got is not None:
            return NumericDerivation(task, user, *got, source="disk")
    coeff, rot, zero, payload = _derive(task, user)
    if folder is not None and payload is not None:
        _write(_path(folder, task, user), key, payload)
    return NumericDerivation(task, user, coeff, rot, zero, source="derived")


def _prepare_one(task, user):
    """Worker of :func:`prepare` (module level, so it pickles)."""
    return numeric_derivation(task, user).source


def prepare(pairs, executor=None):
    """Make sure the cache holds the entries of ``pairs``, deriving the
    missing ones in parallel on ``executor``.

    A program about to use several derivations in several processes (the
    gain maps of every task and user) calls this first: each missing pair
    is derived once, in one worker, instead of one after the other in the
    parent (and again in any worker that does not share its memory).

    Parameters
    ----------
    pairs : iterable of (task, user)
    executor : concurrent.futures.Executor, optional
        Process pool to derive on; without one, or with the cache disabled
        (a worker could not hand its functions back), the pairs are derived
        in this process.

    Returns
    -------
    dict
        ``(task, user) ->`` ``"shipped"`` (the package's code is valid),
        ``"disk"`` (a valid entry was there, or this process holds the
        derivation) or ``"derived"`` (derived now).
    """
    pairs = list(dict.fromkeys(tuple(p) for p in pairs))
    folder = cache_dir()
    if folder is None or executor is None:
        return {p: numeric_derivation(*p).source for p in pairs}
    for p in pairs:  # checked before a file name is formed from them
        _check_names(*p)
    shipped = [p for p in pairs if _from_shipped(*p) is not None]
    missing = [p for p in pairs if p not in shipped
               and _read(_path(folder, *p), _key(*p)) is None]
    futures = [executor.submit(_prepare_one, *p) for p in missing]
    for f in futures:
        f.result()
    return {p: ("shipped" if p in shipped else "derived" if p in missing else "disk")
            for p in pairs}
