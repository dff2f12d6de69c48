"""Design files of the margin gate: read, validated, filled from the paper.

:func:`load_designs` (a regular UTF-8 TOML file of at most
:data:`MAX_FILE_BYTES`, at most :data:`MAX_DESIGNS` designs),
:func:`parse_designs` and :func:`make_design` (the keys of
:data:`DESIGN_KEYS` and :data:`REQUIREMENT_KEYS`, every message naming the
file, the design and the key: :class:`DesignFileError`); the format is
described in :mod:`analysis.gate`.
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

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["MAX_FILE_BYTES", "MAX_DESIGNS", "DESIGN_KEYS", "REQUIREMENT_KEYS",
           "DesignFileError", "Requirements", "Design", "DesignFile", "make_design",
           "parse_designs", "load_designs"]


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
REQUIREMENT_KEYS = ("min_gain_margin", "min_phase_margin_deg", "min_delay_margin_s",
                    "accept_frozen_model")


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
    accept_frozen_model : bool or None
        For a curve whose linearisation varies along its reference
        (:func:`symbolic.fixture_derive.frozen_note`): ``True`` gates on the
        frozen model's stable set and margins, which are NOT proved for the
        moving reference; otherwise (the default) such a design fails
        ("stability NOT proved for the moving reference"), as every figure
        that is not proved fails its requirement.
    """

    min_gain_margin: float | None = None
    min_phase_margin_deg: float | None = None
    min_delay_margin_s: float | None = None
    accept_frozen_model: bool | None = None

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if f.name == "accept_frozen_model":
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"accept_frozen_model={v!r} must be true or false, "
                                     f"got {type(v).__name__}")
                object.__setattr__(self, f.name, bool(v))
            else:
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
    from ..coupled import check_plant, is_coupled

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
