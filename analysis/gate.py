"""Margin gate: fail a CI run when a fixture design loses its margins.

A design file is TOML (read with :mod:`tomllib`, or ``tomli`` on Python
3.10) with one ``[[design]]`` table per design and an optional
``[requirements]`` table::

    [requirements]              # defaults for every design, each optional
    min_gain_margin = 2.0       # factor on the fixture loop gain (1)
    min_phase_margin_deg = 45.0 # deg
    min_delay_margin_s = 0.01   # s

    [[design]]
    name = "path, cooperative"  # unique, non-empty
    task = "path"               # "rcm" or "path"
    user = "human"              # "perfect" or "human"
    k_d = 0.08                  # any keyword left out takes its value
                                # from models.params.paper_design(task, user)

    [design.requirements]       # per-design override of [requirements]
    min_gain_margin = 1.5

    [[design]]                  # a fixture instead of a task (issue 14)
    name = "circle, 20 mm"
    fixture = "circle"          # a built-in name, or "module:attribute" /
                                # "my_fixture.py:Name" (relative to this file)
    user = "perfect"            # keywords left out: paper_design of the
    k_d = 0.05                  # fixture's family (cone: rotation, path:
    fixture_params = { radius = 0.02 }   # translation)

Design keys are the snake_case keywords of the command lines: ``task``,
``user``, ``c``, ``c_tau``, ``k_d``, ``force``, ``servo_period``,
``servo_delay``, ``sensor_period``, ``sensor_latency``, ``human_gain``,
``human_delay`` and ``error_scale`` (SI units, see
:mod:`models.params`), or ``fixture`` (with ``fixture_params``, a table of
numbers or arrays of numbers: the constructor's keywords) in place of
``task``; a fixture module is found relative to the design file's folder.  Anything else is an error, as are wrong types,
out-of-range values and delays that are not whole ticks; every message
names the file, the design and the key.

A controller key given as a range, ``force_filter_hz = [2.0, 40.0]`` (or
``virtual_mass``, ``velocity_bandwidth_hz``; one per design, no ``k_d``:
it is designed), makes the design a search: the cheapest setting in the
range whose design meets the requirements
(:func:`analysis.controller_design.recommend_controller`, :data:`GATE_VALUES`
grid values, forces 0.5-2 times the design's ``force``, for every operator
of the design's box when its operator keys are ranges too).  It passes only when a setting is found and every
requirement is proved; the report names the setting and ``k_d``
(``designed`` in ``--json``).  ``scripts/recommend.py --design FILE``
prints the whole search.

The margins are those of :func:`analysis.margins.margins`: the gain margin
is the factor on the fixture's loop gain ``a`` (eq. 11 through
``g = k_d / (1 - k_d)``) to the nearest instability above; where the loop
also goes unstable when the gain is *reduced* by a factor ``1/gm_low``,
that factor must meet ``min_gain_margin`` too.  An unstable design fails
whatever the requirements, and so does one whose stability is not
certified (``Margins.verified`` False: the eigenvalues call it stable but no
exact stable ``k_d`` piece contains its ``k_d``); a margin that could not be computed fails a
requirement on it ("unverified"), never passes it.

Limits and exit codes
---------------------
:func:`load_designs` reads regular files only (a FIFO, a device or a socket
is refused before anything is read, so the gate never blocks on one) of at
most :data:`MAX_FILE_BYTES` (1 MiB), UTF-8 TOML, with at most
:data:`MAX_DESIGNS` (256) designs.  The bounds come from the work: one
design's margins take 0.1-3 s on one core (the paper's four designs: 2.7 s
in all, in process), so 256 designs are at most about 13 min of CI time;
a design table is 100-300 bytes, so 1 MiB holds many times 256 tables and
parses in well under a second.  Split larger sets
into several files.  Each design's loop model is bounded too
(:data:`symbolic.timing.MAX_LOOP_ORDER`, :data:`symbolic.plants.ENTRY_MAX`):
``human_delay = 10.0`` or ``arm_stiffness = 1e300`` is an invalid design,
named in the message.

``scripts/check_margins.py`` exits with :data:`EXIT_PASS` (0) when every
design passes, :data:`EXIT_FAIL` (1) only when a design was evaluated and
failed, :data:`EXIT_INVALID` (2) for invalid input (usage, a missing,
unreadable, non-regular, oversized, non-UTF-8 or invalid TOML file, an
invalid design or requirement, a design the analysis refuses with a
``ValueError``) and :data:`EXIT_INTERNAL` (3) for an internal error (any
other exception: a bug to report, never a verdict); 130 on Ctrl-C.  In the
report, characters of design names that are not printable (newline, NUL,
...) and backslashes are escaped (:func:`display_name`), so a name cannot
forge a line of the report.

Examples
--------
>>> from analysis.gate import assert_margins
>>> check = assert_margins({"task": "path", "user": "perfect", "k_d": 0.08},
...                        min_gain_margin=2.0)
>>> check.passed, round(check.gain_margin, 4)
(True, 2.7281)
"""

from __future__ import annotations

import math
import numbers
import os
import stat
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from types import MappingProxyType

import numpy as np

from models.params import TASKS, USERS, paper_design
from symbolic import plant_arrays

from .margins import margins

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "EXIT_PASS",
    "EXIT_FAIL",
    "EXIT_INVALID",
    "EXIT_INTERNAL",
    "MAX_FILE_BYTES",
    "MAX_DESIGNS",
    "display_name",
    "DESIGN_KEYS",
    "REQUIREMENT_KEYS",
    "DesignFileError",
    "Requirements",
    "Design",
    "DesignFile",
    "MarginCheck",
    "load_designs",
    "parse_designs",
    "make_design",
    "check_design",
    "check_designs",
    "format_report",
    "assert_margins",
]

#: Exit status of ``scripts/check_margins.py``: every design passed.
EXIT_PASS = 0
#: A design was evaluated and failed its requirements (never anything else).
EXIT_FAIL = 1
#: Invalid input: usage, file, design or requirement (the message names it).
EXIT_INVALID = 2
#: Internal error (an exception that is not an input error): not a verdict.
EXIT_INTERNAL = 3

#: Largest design file read (bytes); see "Limits and exit codes".
MAX_FILE_BYTES = 1 << 20
#: Largest number of ``[[design]]`` tables in one file.
MAX_DESIGNS = 256

#: Keys of a ``[[design]]`` table besides ``name`` and ``requirements``.
DESIGN_KEYS = (
    "task", "fixture", "fixture_params", "user", "c", "c_tau", "k_d", "force", "servo_period",
    "servo_delay", "sensor_period", "sensor_latency", "human_gain",
    "human_delay", "error_scale",
    # the operator's arm impedance (optional, human user; off when absent)
    "arm_mass", "arm_damping", "arm_stiffness", "lever_arm",
    # the controller's own dynamics (optional; off when absent)
    "force_filter_hz", "virtual_mass", "velocity_bandwidth_hz",
)

#: Keys of a ``[requirements]`` table.
REQUIREMENT_KEYS = ("min_gain_margin", "min_phase_margin_deg", "min_delay_margin_s")

# Numeric design keys: (lower, lower_closed, upper, upper_closed, unit).
_RANGES = {
    "c": (0.0, False, math.inf, False, "m/(N s) or rad/(N m s)"),
    "c_tau": (0.0, True, 1.0, True, "1"),
    "k_d": (0.0, True, 1.0, False, "1"),
    "force": (0.0, False, math.inf, False, "N or N m"),
    "servo_period": (0.0, False, math.inf, False, "s"),
    "servo_delay": (0.0, True, math.inf, False, "s"),
    "sensor_period": (0.0, False, math.inf, False, "s"),
    "sensor_latency": (0.0, True, math.inf, False, "s"),
    "human_gain": (0.0, True, math.inf, False, "N/m or N m/rad"),
    "human_delay": (0.0, True, math.inf, False, "s"),
    "error_scale": (0.0, False, math.inf, False, "error unit per m or rad"),
    "arm_mass": (0.0, True, math.inf, False, "kg"),
    "arm_damping": (0.0, True, math.inf, False, "N s/m"),
    "arm_stiffness": (0.0, True, math.inf, False, "N/m"),
    "lever_arm": (0.0, False, math.inf, False, "m"),
    "force_filter_hz": (0.0, False, math.inf, False, "Hz"),
    "virtual_mass": (0.0, True, math.inf, False, "kg or kg m^2"),
    "velocity_bandwidth_hz": (0.0, False, math.inf, False, "Hz"),
}

_REQ_RANGES = {
    "min_gain_margin": (1.0, True, math.inf, False, "1"),
    "min_phase_margin_deg": (0.0, True, 180.0, True, "deg"),
    "min_delay_margin_s": (0.0, True, math.inf, False, "s"),
}


class DesignFileError(ValueError):
    """An invalid design file; the message names the design and the key."""


def _interval(lo, lo_closed, hi, hi_closed):
    left = "[" if lo_closed else "("
    right = "]" if hi_closed else ")"
    return f"{left}{lo:g}, {hi:g}{right}"


def _check_real(value, key, spec):
    """Return ``value`` as float if it is a real in range, else raise."""
    lo, lo_closed, hi, hi_closed, unit = spec
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(
            f"{key}={value!r} must be a number ({unit}), got {type(value).__name__}"
        )
    v = float(value)
    ok_lo = v >= lo if lo_closed else v > lo
    ok_hi = v <= hi if hi_closed else v < hi
    if not (math.isfinite(v) and ok_lo and ok_hi):
        raise ValueError(
            f"{key}={v:g} is outside {_interval(lo, lo_closed, hi, hi_closed)} ({unit})"
        )
    return v


@dataclass(frozen=True)
class Requirements:
    """Minimum margins a design must meet; ``None`` means no requirement.

    Attributes
    ----------
    min_gain_margin : float or None
        Smallest allowed gain margin (factor on the fixture loop gain, >= 1).
    min_phase_margin_deg : float or None
        Smallest allowed phase margin (deg, in [0, 180]).
    min_delay_margin_s : float or None
        Smallest allowed delay margin (s, >= 0).
    """

    min_gain_margin: float | None = None
    min_phase_margin_deg: float | None = None
    min_delay_margin_s: float | None = None

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                object.__setattr__(self, f.name, _check_real(v, f.name, _REQ_RANGES[f.name]))

    def updated(self, other):
        """These requirements with the non-``None`` entries of ``other``."""
        new = {f.name: getattr(other, f.name) for f in fields(other)
               if getattr(other, f.name) is not None}
        return replace(self, **new)

    def as_dict(self):
        """The requirements as a dict (``None`` kept)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Design:
    """A named design: every canonical keyword and its requirements.

    Attributes
    ----------
    name : str
        Unique design name.
    params : Mapping
        All keywords of :func:`symbolic.closed_loop` (``task``, ``user``,
        ``k_d`` included), those not given taken from
        :func:`models.params.paper_design`.
    requirements : Requirements
        The requirements that apply (file-wide, then per-design override).
    """

    name: str
    params: MappingProxyType
    requirements: Requirements = field(default_factory=Requirements)

    @property
    def task(self):
        return self.params["task"]

    @property
    def user(self):
        return self.params["user"]


@dataclass(frozen=True)
class DesignFile:
    """A parsed design file.

    Attributes
    ----------
    path : str or None
        Where it was read from.
    designs : tuple of Design
        In file order, with the requirements already merged.
    requirements : Requirements
        The file-wide ``[requirements]``.
    """

    path: str | None
    designs: tuple
    requirements: Requirements


def _validate_plant(params):
    """The plant's own checks: whole ticks, human keywords with the perfect
    user, ... (raises ValueError naming the keyword); an operator box at
    both of its corners."""
    p = dict(params)
    task, user = p.pop("task"), p.pop("user")
    from .coupled import check_plant, is_coupled

    if is_coupled(task, user):  # its m x m loop (analysis.coupled)
        check_plant(task, user, **p)
        return
    ranges = {k: v for k, v in p.items() if isinstance(v, tuple)}
    for end in ((0, 1) if ranges else (None,)):
        plant_arrays(task, user, **{**p, **({} if end is None else
                                            {k: v[end] for k, v in ranges.items()})})


#: Keys that may be a range ``[lo, hi]`` (an operator box, analysis.robust).
_RANGE_KEYS = ("arm_mass", "arm_damping", "arm_stiffness", "human_gain", "human_delay")

#: Controller keys that may be a range ``[lo, hi]``, ``0 < lo < hi``: a design
#: variable (:func:`analysis.controller_design.recommend_controller`; one per design).
_DESIGN_RANGE_KEYS = ("force_filter_hz", "virtual_mass", "velocity_bandwidth_hz")


def _fixture_task(keywords, base_dir):
    """The fixture of ``fixture`` / ``fixture_params`` (ValueError naming the key)."""
    from models.fixtures.registry import PAPER_TASKS, resolve_fixture

    if "task" in keywords:
        raise ValueError(f"fixture={keywords['fixture']!r} and task="
                         f"{keywords['task']!r} both given (allowed: one of them)")
    spec = keywords["fixture"]
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"fixture={spec!r} must be a built-in fixture name or "
                         "'module:attribute' (a string)")
    raw = keywords.get("fixture_params", {})
    if not isinstance(raw, Mapping):
        raise ValueError(f"fixture_params={raw!r} must be a table of numbers")
    params = {}
    for k, v in raw.items():
        vals = v if isinstance(v, (list, tuple)) else [v]
        if not vals or any(isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real)
                           for x in vals):
            raise ValueError(f"fixture_params={dict(raw)!r}: {k} = {v!r} must be a number "
                             "or an array of numbers")
        params[str(k)] = tuple(float(x) for x in vals) if isinstance(v, (list, tuple)) \
            else float(v)
    if spec in PAPER_TASKS:
        if params:
            raise ValueError(f"fixture={spec!r} is the paper's design and takes no "
                             f"fixture_params (got {sorted(params)}; use fixture = "
                             f"{'cone' if spec == 'rcm' else 'sine'!r})")
        return spec
    try:
        return resolve_fixture(spec, params, base_dir=base_dir)
    except ValueError as exc:
        msg = str(exc).replace("task=", "fixture=", 1)
        raise ValueError(msg if msg.startswith("fixture=") else f"fixture={spec!r}: {msg}") \
            from None


def _task_name(task):
    return task if isinstance(task, str) else f"fixture {task.name}"


def make_design(keywords, *, name=None, requirements=None, base_dir=None):
    """Validate design keywords and fill the missing ones from the paper.

    Parameters
    ----------
    keywords : Mapping
        ``task`` (``"rcm"``, ``"path"`` or a :class:`models.fixtures.Fixture`)
        or ``fixture`` (a built-in name or ``"module:attribute"``, with
        ``fixture_params``), ``user`` (required) and any of
        :data:`DESIGN_KEYS`.
    name : str, optional
        Default ``"<task>/<user>"``.
    requirements : Requirements, optional
    base_dir : str, optional
        Folder a fixture module is found in (the design file's).

    Returns
    -------
    Design

    Raises
    ------
    TypeError
        For a key that is not a design keyword.
    ValueError
        For a missing task/user, a wrong type or an out-of-range value; the
        message names the key.

    Examples
    --------
    >>> d = make_design({"task": "path", "user": "human", "k_d": 0.1})
    >>> d.name, d.params["k_d"], d.params["sensor_period"]
    ('path/human', 0.1, 0.03333333333333333)
    """
    if not isinstance(keywords, Mapping):
        raise TypeError(
            f"design={keywords!r} must be a Design or a mapping of design keywords "
            f"(task, user and any of {', '.join(DESIGN_KEYS)}); got "
            f"{type(keywords).__name__}")
    keywords = dict(keywords)
    variables = [k for k in _DESIGN_RANGE_KEYS if isinstance(keywords.get(k), (list, tuple))]
    if len(variables) > 1:
        raise ValueError(f"{variables[1]}={keywords[variables[1]]!r}: one controller range "
                         f"per design (got {', '.join(variables)}; one design each)")
    if variables and "k_d" in keywords:
        raise ValueError(f"k_d={keywords['k_d']!r}: with {variables[0]} a range the "
                         f"design's k_d is designed (drop k_d)")
    unknown = sorted(set(keywords) - set(DESIGN_KEYS))
    if unknown:
        raise TypeError(
            f"unknown design key {unknown[0]!r}; allowed: {', '.join(DESIGN_KEYS)}"
        )
    if "fixture" in keywords:
        keywords["task"] = _fixture_task(keywords, base_dir)
        del keywords["fixture"]
    elif "fixture_params" in keywords:
        raise ValueError("fixture_params given without fixture (allowed: with "
                         "fixture = a built-in name or 'module:attribute')")
    keywords.pop("fixture_params", None)
    from models.fixtures.registry import is_fixture

    for key, allowed in (("task", TASKS), ("user", USERS)):
        if key not in keywords:
            raise ValueError(f"{key} is required (one of {', '.join(allowed)}"
                             + (", or fixture = ..." if key == "task" else "") + ")")
        if key == "task" and is_fixture(keywords[key]):
            continue
        if keywords[key] not in allowed:
            raise ValueError(f"{key}={keywords[key]!r} is not one of {', '.join(allowed)}"
                             + (" (a fixture: key fixture)" if key == "task" else ""))
    params = paper_design(keywords["task"], keywords["user"])
    for key, value in keywords.items():
        if key in ("task", "user"):
            params[key] = value
        elif key in _RANGE_KEYS + _DESIGN_RANGE_KEYS and isinstance(value, (list, tuple)):
            if len(value) != 2:
                raise ValueError(f"{key}={value!r} must be a number or a range "
                                 f"[lo, hi] of two numbers")
            lo, hi = (_check_real(v, key, _RANGES[key]) for v in value)
            if key in _DESIGN_RANGE_KEYS and not 0.0 < lo < hi:
                raise ValueError(f"{key}={value!r}: a design range needs 0 < lo < hi")
            if not lo <= hi:
                raise ValueError(f"{key}={value!r}: a range needs lo <= hi")
            params[key] = (lo, hi)
        else:
            params[key] = _check_real(value, key, _RANGES[key])
    _validate_plant(params)
    if name is None:
        name = f"{_task_name(params['task'])}/{params['user']}"
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"name={name!r} must be a non-empty string")
    return Design(name, MappingProxyType(params), requirements or Requirements())


def _reject_unknown(keys, allowed, where, *, within="", listed=None):
    """A :class:`DesignFileError` naming the first key not in ``allowed``."""
    unknown = sorted(set(keys) - set(allowed))
    if unknown:
        raise DesignFileError(
            f"{where}: unknown key {unknown[0]!r}{within}; allowed: "
            f"{', '.join(allowed if listed is None else listed)}"
        )


def _parse_requirements(table, where):
    if not isinstance(table, dict):
        raise DesignFileError(f"{where}: requirements must be a table, got {table!r}")
    _reject_unknown(table, REQUIREMENT_KEYS, where, within=" in requirements")
    try:
        return Requirements(**table)
    except ValueError as exc:
        raise DesignFileError(f"{where}: requirements: {exc}") from None


def parse_designs(data, *, path=None):
    """Validate the parsed TOML of a design file.

    Parameters
    ----------
    data : dict
        Output of :func:`tomllib.loads`.
    path : str, optional
        File name for the messages.

    Returns
    -------
    DesignFile

    Raises
    ------
    DesignFileError
        Naming the design (by name, or by position when it has none) and key.

    Examples
    --------
    >>> f = parse_designs({"design": [{"name": "a", "task": "rcm",
    ...                                "user": "perfect"}]})
    >>> [d.name for d in f.designs]
    ['a']
    """
    where = path or "<designs>"
    if not isinstance(data, dict):
        raise DesignFileError(f"{where}: top level must be a table")
    unknown = sorted(set(data) - {"design", "requirements"})
    if unknown:
        raise DesignFileError(
            f"{where}: unknown top-level key {unknown[0]!r}; allowed: design, requirements"
        )
    base = _parse_requirements(data.get("requirements", {}), f"{where}: [requirements]")
    tables = data.get("design")
    if tables is None:
        raise DesignFileError(f"{where}: no [[design]] table")
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise DesignFileError(f"{where}: 'design' must be an array of tables ([[design]])")
    if not tables:
        raise DesignFileError(f"{where}: no [[design]] table")
    if len(tables) > MAX_DESIGNS:
        raise DesignFileError(
            f"{where}: {len(tables)} designs (allowed: at most {MAX_DESIGNS}, "
            f"analysis.gate.MAX_DESIGNS, at most about 13 min of margins on one core; "
            f"split the designs into several files)"
        )
    base_dir = os.path.dirname(os.path.abspath(path)) if path else None
    designs, names = [], set()
    for i, table in enumerate(tables, 1):
        label = table.get("name")
        dwhere = (f"{where}: design {label!r}" if isinstance(label, str) and label.strip()
                  else f"{where}: design #{i}")
        if "name" not in table:
            raise DesignFileError(f"{dwhere}: key 'name' is missing")
        if not isinstance(label, str) or not label.strip():
            raise DesignFileError(f"{dwhere}: key 'name'={label!r} must be a non-empty string")
        if label in names:
            raise DesignFileError(f"{dwhere}: key 'name': duplicate design name")
        names.add(label)
        reqs = base
        if "requirements" in table:
            reqs = base.updated(_parse_requirements(table["requirements"],
                                                    f"{dwhere}: [design.requirements]"))
        keywords = {k: v for k, v in table.items() if k not in ("name", "requirements")}
        _reject_unknown(keywords, DESIGN_KEYS, dwhere,
                        listed=("name", "requirements") + DESIGN_KEYS)
        try:
            designs.append(make_design(keywords, name=label, requirements=reqs,
                                       base_dir=base_dir))
        except ValueError as exc:
            msg = str(exc)
            key = msg.split("=", 1)[0].split(" ", 1)[0]
            prefix = f"key {key!r}: " if key in DESIGN_KEYS else ""
            raise DesignFileError(f"{dwhere}: {prefix}{msg}") from None
    return DesignFile(path, tuple(designs), base)


def _read_regular(path):
    """The bytes of a regular file of at most :data:`MAX_FILE_BYTES`.

    The file is opened non-blocking and checked with ``fstat`` before any
    read: a FIFO, a device or a socket is refused instead of blocking.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)
                     | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise DesignFileError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise DesignFileError(f"{path}: is a directory, not a TOML file") from None
    except OSError as exc:
        raise DesignFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise DesignFileError(f"{path}: is a directory, not a TOML file")
        if not stat.S_ISREG(info.st_mode):
            kind = ("a FIFO" if stat.S_ISFIFO(info.st_mode) else
                    "a socket" if stat.S_ISSOCK(info.st_mode) else
                    "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode)
                    else "not a regular file")
            raise DesignFileError(
                f"{path}: is {kind}, not a regular file (the gate reads regular "
                f"files only, so that it cannot block)")
        too_big = DesignFileError(
            f"{path}: larger than {MAX_FILE_BYTES} bytes (allowed: at most "
            f"{MAX_FILE_BYTES}, analysis.gate.MAX_FILE_BYTES; split the "
            f"designs into several files)")
        if info.st_size > MAX_FILE_BYTES:
            raise too_big
        chunks, size = [], 0
        while size <= MAX_FILE_BYTES:
            chunk = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > MAX_FILE_BYTES:  # grew while being read
            raise too_big
        return b"".join(chunks)
    except OSError as exc:
        raise DesignFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def load_designs(path):
    """Read and validate a TOML design file.

    Parameters
    ----------
    path : str or os.PathLike
        A regular file of at most :data:`MAX_FILE_BYTES`, UTF-8 TOML.

    Returns
    -------
    DesignFile

    Raises
    ------
    DesignFileError
        Missing, unreadable, non-regular (FIFO, device, socket) or oversized
        file, text that is not UTF-8, invalid or too deeply nested TOML, more
        than :data:`MAX_DESIGNS` designs, or invalid content.
    """
    path = os.fspath(path)
    raw = _read_regular(path)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DesignFileError(
            f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start}; a design file is UTF-8 TOML)") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignFileError(f"{path}: invalid TOML: {exc}") from None
    except RecursionError:
        raise DesignFileError(
            f"{path}: invalid TOML: arrays or tables nested too deeply for the "
            f"parser (a design file needs two levels)") from None
    return parse_designs(data, path=path)


# ------------------------------------------------------------------ checking
@dataclass(frozen=True)
class MarginCheck:
    """Margins of one design against its requirements.

    Attributes
    ----------
    name : str
    stable : bool
        Closed loop asymptotically stable (spectral radius < 1).
    gain_margin : float
        Factor on the fixture loop gain to instability above (1; inf if
        none).
    lower_gain_margin : float or None
        Factor below 1 at which the loop goes unstable when the gain is
        reduced, or None where reducing the gain keeps it stable.
    phase_margin_deg : float
        Phase margin (deg; inf without a gain crossover).
    delay_margin_s : float
        Extra loop delay tolerated (s; inf without a gain crossover).
    requirements : Requirements
    failures : tuple of str
        Why it failed (empty when it passed); an unstable design's first
        failure gives its spectral radius and ``k_d``.
    spectral_radius : float
        Of the closed loop, per model step (>= 1: unstable).
    designed : dict or None
        For a design with a controller range: the setting found
        (``variable``, ``value``, ``k_d``, ``verdict``, ``proof``), or
        None.
    """

    name: str
    stable: bool
    gain_margin: float
    lower_gain_margin: float | None
    phase_margin_deg: float
    delay_margin_s: float
    requirements: Requirements
    failures: tuple
    spectral_radius: float = math.nan
    designed: dict | None = None

    @property
    def passed(self):
        """True when there is no failure."""
        return not self.failures

    @property
    def verdict(self):
        return "PASS" if self.passed else "FAIL"


def _as_float(value):
    if value is None:
        return math.nan
    return float(value)


def check_design(design, requirements=None):
    """Compute a design's margins and compare them with its requirements.

    Parameters
    ----------
    design : Design or Mapping
        A :class:`Design`, or keywords for :func:`make_design`.
    requirements : Requirements, optional
        Replaces ``design.requirements`` entries that are not ``None``.

    Returns
    -------
    MarginCheck
    """
    if not isinstance(design, Design):
        design = make_design(design)
    reqs = design.requirements
    if requirements is not None:
        reqs = reqs.updated(requirements)
    params = dict(design.params)
    task, user = params.pop("task"), params.pop("user")
    if any(isinstance(params.get(k), tuple) for k in _DESIGN_RANGE_KEYS):
        return _check_controller_design(design.name, task, user, params, reqs)
    # the verdict uses vfstab's checked figures only: python-control's
    # cross-check (6 of the 9 s of designs/paper.toml) is not run here
    m = margins(task, user, python_control=False, **params)
    stable = bool(m.stable)
    gm = _as_float(m.gain_margin)
    gm_low = m.lower_gain_margin
    gm_low = None if gm_low is None or not math.isfinite(float(gm_low)) or float(gm_low) <= 0 \
        else float(gm_low)
    pm = _as_float(m.phase_margin_deg)
    dm = _as_float(m.delay_margin_s)
    failures = []
    if not stable and getattr(m, "stable_set", None) is not None:
        failures.append(f"not stable for every operator in the box: k_d = {m.k_d:g} is "
                        f"outside the robust set {m.stable_set.describe()} (largest "
                        f"spectral radius over {m.sampled} sampled operators "
                        f"{m.spectral_radius:.4g})")
    elif not stable:
        failures.append(f"unstable: spectral radius {m.spectral_radius:.4g} "
                        f"at k_d = {m.k_d:g}")
    elif not m.verified:
        # stable by eigenvalues only: no exact stable k_d piece contains k_d
        failures.append("stability not certified (no exact stable k_d piece "
                        "contains k_d)")
    checks = (
        ("gain margin", gm, reqs.min_gain_margin, "{:.3g}"),
        ("phase margin", pm, reqs.min_phase_margin_deg, "{:.3g} deg"),
        ("delay margin", dm, reqs.min_delay_margin_s, "{:.3g} s"),
    )
    box = getattr(m, "stable_set", None) is not None  # an operator box
    for label, value, need, fmt in checks:
        if need is None or not stable:
            continue
        bounds = getattr(m, label.split()[0] + "_margin_bounds", None) if box else None
        if box and label != "gain margin" and not (value < need) and \
                not (bounds is not None and bounds[0] >= need):
            # over a box the value is the smallest found (a real operator's:
            # an upper bound of the worst case); a pass needs the certified
            # lower bound (analysis.robust_rotation)
            how = ("certified worst in [" + fmt.format(bounds[0]) + ", "
                   + fmt.format(bounds[1]) + "]") if bounds is not None else \
                f"smallest over {m.sampled} sampled operators {fmt.format(value)}"
            failures.append(f"{label} over the operator box not proved ({how}, "
                            f"required >= {fmt.format(need)})")
            continue
        if math.isnan(value):
            failures.append(f"{label} unverified (required >= {fmt.format(need)})")
        elif value < need:
            failures.append(f"{label} {fmt.format(value)} < {fmt.format(need)}")
    if stable and reqs.min_gain_margin is not None and gm_low is not None:
        factor = 1.0 / gm_low
        if factor < reqs.min_gain_margin:
            failures.append(
                f"lower gain margin 1/{factor:.3g} (unstable at {gm_low:.3g} x gain) "
                f"< {reqs.min_gain_margin:.3g}"
            )
    return MarginCheck(design.name, stable, gm, gm_low, pm, dm, reqs, tuple(failures),
                       float(m.spectral_radius))


#: Grid values of a controller range in the gate (each a set of exact stable
#: sets per grid force; the full designs cost 10 s to minutes each).
GATE_VALUES = 5


def _check_controller_design(name, task, user, params, reqs):
    """A design with a controller range: the cheapest setting in it meeting the
    requirements (:func:`analysis.controller_design.recommend_controller`,
    :data:`GATE_VALUES` grid values); it passes only when one is found and
    proved (over an operator box, a phase or delay requirement is sampled and
    so never proved: reported as a failure "not proved", as for margins)."""
    from .controller_design import recommend_controller

    params.pop("k_d", None)  # designed, not given (make_design refuses a k_d)
    F = float(params.pop("force"))  # the design's forces: 0.5-2 x its force
    gm = 1.0 if reqs.min_gain_margin is None else reqs.min_gain_margin
    r = recommend_controller(task, user, n_values=GATE_VALUES, min_gain_margin=gm,
                             force_range=(0.5 * F, 2.0 * F),
                             min_phase_margin_deg=reqs.min_phase_margin_deg,
                             min_delay_margin_s=reqs.min_delay_margin_s, **params)
    d = r.design
    var = r.variable
    lo, hi = r.values[0], r.values[-1]
    failures = []
    found = d is not None and d.k_d is not None and bool(d.feasible)
    if not found:
        failures.append(f"no {var} in [{lo:g}, {hi:g}] meets the requirements"
                        + (" for every operator in the box" if r.box else "")
                        + ("" if r.certified else " (k_d sets NOT certified)"))
    else:
        for key, label in (("feasibility (stability, gain margin)",
                            "stability and gain margin"),
                           ("phase_margin_deg", "phase margin"),
                           ("delay_margin_s", "delay margin")):
            how = r.proof.get(key)
            need = {"phase_margin_deg": reqs.min_phase_margin_deg,
                    "delay_margin_s": reqs.min_delay_margin_s}.get(key, gm)
            if need is not None and how in ("NOT certified", "sampled"):
                failures.append(f"{label} at {var} = {r.recommended:.6g} not proved "
                                f"for every operator in the box ({how})")
    designed = dict(variable=var, value=r.recommended,
                    k_d=None if d is None else d.k_d, verdict=r.verdict(),
                    proof=dict(r.proof), box={k: list(v) for k, v in r.box.items()})

    def num(x):
        return math.nan if x is None else float(x)

    return MarginCheck(name, found, num(getattr(d, "gain_margin", None)),
                       getattr(d, "lower_gain_margin", None),
                       num(getattr(d, "phase_margin_deg", None)),
                       num(getattr(d, "delay_margin_s", None)), reqs, tuple(failures),
                       num(getattr(d, "spectral_radius", None)), designed)


def check_designs(designs):
    """:func:`check_design` for each design of a file (or an iterable)."""
    if isinstance(designs, DesignFile):
        designs = designs.designs
    return [check_design(d) for d in designs]


def display_name(name):
    """``name`` with backslashes and non-printable characters escaped.

    A design name comes from the user's file; escaping newlines, NUL and
    other control or separator characters keeps every design on one line
    of the report (a name cannot forge a ``PASS`` line).

    Examples
    --------
    >>> print(display_name("a\\nb: PASS\\x00"))
    a\\nb: PASS\\x00
    >>> display_name("path, cooperative")
    'path, cooperative'
    """
    out = []
    for ch in str(name):
        if ch == "\\":
            out.append("\\\\")
        elif ch.isprintable():
            out.append(ch)
        else:
            out.append(ch.encode("unicode_escape").decode("ascii"))
    return "".join(out)


def _fmt(value, unit=""):
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if math.isinf(value):
        return "inf"
    return f"{value:.4g}{unit}"


def _fmt_req(value, unit=""):
    return "-" if value is None else f">= {value:.4g}{unit}"


def format_report(checks):
    """Plain-text table: design, stable, margins, requirements, verdict.

    Parameters
    ----------
    checks : iterable of MarginCheck

    Returns
    -------
    str
        One header line, one line per design, then one line per failure.
    """
    checks = list(checks)
    header = ("design", "stable", "gain margin", "phase margin", "delay margin", "verdict")
    rows = []
    for c in checks:
        gm = _fmt(c.gain_margin)
        if c.lower_gain_margin is not None:
            gm += f" (low {_fmt(c.lower_gain_margin)})"
        r = c.requirements
        rows.append((
            display_name(c.name),
            "yes" if c.stable else f"NO (rho {c.spectral_radius:.4g})",
            f"{gm} [{_fmt_req(r.min_gain_margin)}]",
            f"{_fmt(c.phase_margin_deg, ' deg')} [{_fmt_req(r.min_phase_margin_deg, ' deg')}]",
            f"{_fmt(c.delay_margin_s, ' s')} [{_fmt_req(r.min_delay_margin_s, ' s')}]",
            c.verdict,
        ))
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip()]
    lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip() for row in rows]
    for c in checks:
        for failure in c.failures:
            lines.append(f"{display_name(c.name)}: FAIL: {failure}")
    for c in checks:
        if c.designed is not None and c.designed["value"] is not None:
            k = c.designed["k_d"]
            lines.append(f"{display_name(c.name)}: designed {c.designed['variable']} = "
                         f"{c.designed['value']:.6g}"
                         + ("" if k is None else f", k_d = {k:.6g}")
                         + f" ({c.designed['verdict']})")
    n_fail = sum(not c.passed for c in checks)
    lines.append(f"{len(checks) - n_fail} of {len(checks)} designs pass")
    return "\n".join(lines)


def assert_margins(design, *, min_gain_margin=None, min_phase_margin_deg=None,
                   min_delay_margin_s=None):
    """Assert that a design is stable and meets margin requirements.

    For use in a user's own test suite.

    Parameters
    ----------
    design : Design or Mapping
        A :class:`Design` or keywords (``task``, ``user`` and any of
        :data:`DESIGN_KEYS`; missing ones from the paper's design).
    min_gain_margin, min_phase_margin_deg, min_delay_margin_s : float, optional
        Requirements (1, deg, s); they override the design's own.

    Returns
    -------
    MarginCheck
        When the design passes.

    Raises
    ------
    AssertionError
        With the report of :func:`format_report` when it fails.
    ValueError, TypeError
        For invalid design keywords or requirements.

    Examples
    --------
    >>> try:
    ...     assert_margins({"task": "path", "user": "human", "k_d": 0.5})
    ... except AssertionError as exc:
    ...     print(str(exc).splitlines()[-1])
    0 of 1 designs pass
    """
    reqs = Requirements(min_gain_margin, min_phase_margin_deg, min_delay_margin_s)
    check = check_design(design, reqs)
    if not check.passed:
        raise AssertionError(format_report([check]))
    return check
