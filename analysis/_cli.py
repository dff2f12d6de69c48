"""Shared command-line plumbing of the scripts (private; no science here).

One place for the model options of ``scripts/stable_kd.py``,
``scripts/margins.py``, ``scripts/root_locus.py`` and the scripts that reuse
them (``scripts/gain_map.py``, ``scripts/check_margins.py``): option names are
the keywords of :func:`symbolic.closed_loop` in kebab case (``--c-tau``,
``--servo-period``, ...), SI units, and any option not given takes
:func:`models.params.paper_design` ``(task, user)``.  Library ``ValueError``
messages are turned into ``parser.error`` calls naming the option (exit code
2, one error line).  JSON output uses ``null`` for infinite or undefined
numbers.  Files are written atomically (temporary file, then
:func:`os.replace`).

Typical use in a script::

    parser = build_parser("stable_kd.py", "Stable k_d intervals.", k_d=False)
    args = parser.parse_args(argv)
    task, user, kw = design_from_args(parser, args, k_d=False)
    result = call_or_exit(parser, stable_kd_intervals, task, user, **kw)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile

import numpy as np

from models.params import ARM_KEYWORDS, TASKS, USERS, paper_design

__all__ = [
    "MODEL_OPTIONS",
    "add_model_options",
    "add_design_arguments",
    "build_parser",
    "model_keywords",
    "option_for",
    "name_option",
    "design_from_args",
    "call_or_exit",
    "json_safe",
    "dumps",
    "atomic_write_text",
    "atomic_savefig",
]

#: The model keywords, in the order of :func:`symbolic.closed_loop`.
MODEL_OPTIONS = ("c", "c_tau", "k_d", "force", "servo_period", "servo_delay",
                 "sensor_period", "sensor_latency", "human_gain", "human_delay",
                 "error_scale")

_HELP = {
    "c": "admittance gain c > 0 (m/(N s) path, rad/(N m s) cone)",
    "c_tau": "non-preferred compliance ratio c_tau in [0, 1]",
    "k_d": "closed-loop gain k_d of eq. (11) in [0, 1)",
    "force": "user force F > 0 along the preferred direction (N; N m for the cone)",
    "servo_period": "servo period T > 0 (s)",
    "servo_delay": "servo delay (s, whole ticks of T)",
    "sensor_period": "sensor frame period (s, whole ticks of T)",
    "sensor_latency": "sensor latency (s, whole frames)",
    "human_gain": "human corrective gain K_h >= 0 (N/m; N m/rad for the cone; human user)",
    "human_delay": "human visuomotor delay (s, whole ticks; human user)",
    "error_scale": "measured-error unit per m (path) or per rad (cone), > 0",
    "arm_mass": "operator's arm mass M >= 0 along the error (kg; human user; default 0: "
                "no arm; van Beek et al. 2015: 0.554)",
    "arm_damping": "operator's arm damping B >= 0 (N s/m; human user; van Beek: 6.45)",
    "arm_stiffness": "operator's arm stiffness K >= 0 (N/m; human user; van Beek: 135)",
    "lever_arm": "cone: remote centre to hand r > 0 (m, default 0.1)",
}


def option_for(key):
    """``"--servo-delay"`` for ``"servo_delay"``; None for other names."""
    return "--" + key.replace("_", "-") if key in MODEL_OPTIONS + ARM_KEYWORDS + (
        "task", "user") else None


def add_model_options(parser, k_d=True, arm=False):
    """Add ``--c``, ``--c-tau``, ... (``--k-d`` if ``k_d``; ``--arm-mass``,
    ``--arm-damping``, ``--arm-stiffness``, ``--lever-arm`` if ``arm``),
    default None."""
    group = parser.add_argument_group(
        "model (SI units; default: models.params.paper_design(task, user))")
    for key in MODEL_OPTIONS + (ARM_KEYWORDS if arm else ()):
        if key == "k_d" and not k_d:
            continue
        group.add_argument(option_for(key), dest=key, type=float, default=None,
                           metavar=key.upper(), help=_HELP[key])
    return group


def add_design_arguments(parser, *, k_d=False, json_help=None):
    """``--task``, ``--user`` (required), the model options and ``--json``."""
    parser.add_argument("--task", required=True, choices=TASKS,
                        help="rcm (cone, section IV) or path (section V)")
    parser.add_argument("--user", required=True, choices=USERS,
                        help="perfect (autonomous) or human (operator model)")
    add_model_options(parser, k_d=k_d, arm=True)
    parser.add_argument("--json", action="store_true",
                        help=json_help or "print one JSON object on stdout "
                        "(infinite or undefined numbers are null)")


def build_parser(prog, description, *, k_d=False, json_help=None, epilog=None):
    """An :class:`argparse.ArgumentParser` with :func:`add_design_arguments`."""
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog)
    add_design_arguments(parser, k_d=k_d, json_help=json_help)
    return parser


def model_keywords(args):
    """The model keywords given on the command line (None dropped)."""
    return {k: getattr(args, k) for k in MODEL_OPTIONS + ARM_KEYWORDS
            if getattr(args, k, None) is not None}


def name_option(msg):
    """Prefix a library error message with the option it is about.

    >>> name_option("servo_delay=0.005 s is not a whole multiple of ...")
    '--servo-delay: servo_delay=0.005 s is not a whole multiple of ...'
    """
    msg = " ".join(str(msg).split())  # one line
    key = msg.split("=", 1)[0].strip()
    opt = option_for(key)
    if opt is None:  # messages like "param arrays ..." or "bounds=..."
        for k in sorted(MODEL_OPTIONS + ARM_KEYWORDS, key=len, reverse=True):
            if f"{k}=" in msg:
                opt = option_for(k)
                break
    return f"{opt}: {msg}" if opt else msg


def design_from_args(parser, args, *, k_d=False):
    """``(task, user, keywords)``: defaults filled and values validated.

    Every keyword not given takes :func:`models.params.paper_design`; the
    full set is validated by building the plant once, and a ``ValueError``
    becomes ``parser.error`` naming the option.
    """
    import symbolic

    task, user = args.task, args.user
    kw = paper_design(task, user)
    kw.update(model_keywords(args))
    try:
        symbolic.plant_arrays(task, user, **kw)
    except ValueError as exc:
        parser.error(name_option(exc))
    if not k_d:
        kw.pop("k_d")
    return task, user, kw


def call_or_exit(parser, func, *args, **kwargs):
    """``func(*args, **kwargs)``; a ``ValueError`` exits 2 naming the option."""
    try:
        return func(*args, **kwargs)
    except ValueError as exc:
        parser.error(name_option(exc))


def json_safe(obj):
    """Recursively convert to JSON types; inf and nan become None."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, complex):
        return [json_safe(obj.real), json_safe(obj.imag)]
    return obj


def dumps(obj):
    """One-line strict JSON of :func:`json_safe` ``(obj)``."""
    return json.dumps(json_safe(obj), allow_nan=False)


def _atomic(path, write):
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    suffix = os.path.splitext(path)[1]
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp_", suffix=suffix)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def atomic_write_text(path, text):
    """Write ``text`` to ``path`` atomically; returns the path."""
    def write(tmp):
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    return _atomic(path, write)


def atomic_savefig(fig, path, **kwargs):
    """``fig.savefig`` to ``path`` atomically (format from the suffix)."""
    fmt = os.path.splitext(os.fspath(path))[1].lstrip(".") or "png"
    return _atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, **kwargs))
