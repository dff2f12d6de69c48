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

Modules
-------
``designs``
    Design files: :func:`load_designs`, :func:`parse_designs`,
    :func:`make_design`, :class:`Requirements`, :class:`Design`.
``check``
    The verdict: :func:`check_design`, :func:`check_designs`,
    :func:`assert_margins`, :class:`MarginCheck`.
``report``
    :func:`format_report`, :func:`display_name` and the exit codes.

Examples
--------
>>> from analysis.gate import assert_margins
>>> check = assert_margins({"task": "path", "user": "perfect", "k_d": 0.08},
...                        min_gain_margin=2.0)
>>> check.passed, round(check.gain_margin, 4)
(True, 2.7281)
"""

from __future__ import annotations

from .check import (GATE_VALUES, MarginCheck, assert_margins, check_design,  # noqa: F401
                    check_designs)
from .designs import (DESIGN_KEYS, MAX_DESIGNS, MAX_FILE_BYTES, REQUIREMENT_KEYS, Design,
                      DesignFile, DesignFileError, Requirements, load_designs, make_design,
                      parse_designs)
from .report import EXIT_FAIL, EXIT_INTERNAL, EXIT_INVALID, EXIT_PASS, display_name, format_report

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
