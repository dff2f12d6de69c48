"""The gate's report and exit codes.

:func:`format_report` (a plain-text table, design names escaped by
:func:`display_name` so that a name cannot forge a line) and the exit
statuses of ``scripts/check_margins.py``: :data:`EXIT_PASS`,
:data:`EXIT_FAIL`, :data:`EXIT_INVALID`, :data:`EXIT_INTERNAL`.
"""

from __future__ import annotations

import math

__all__ = ["EXIT_PASS", "EXIT_FAIL", "EXIT_INVALID", "EXIT_INTERNAL", "display_name",
           "format_report"]


#: Exit status of ``scripts/check_margins.py``: every design passed.
EXIT_PASS = 0


#: A design was evaluated and failed its requirements (never anything else).
EXIT_FAIL = 1


#: Invalid input: usage, file, design or requirement (the message names it).
EXIT_INVALID = 2


#: Internal error (an exception that is not an input error): not a verdict.
EXIT_INTERNAL = 3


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
    for c in checks:
        for note in getattr(c, "notes", ()):
            lines.append(f"{display_name(c.name)}: NOTE: {note}")
    n_fail = sum(not c.passed for c in checks)
    lines.append(f"{len(checks) - n_fail} of {len(checks)} designs pass")
    return "\n".join(lines)
