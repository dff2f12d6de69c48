"""Shared command-line plumbing of the scripts (private; no science here).

One place for the model options of ``scripts/stable_kd.py``,
``scripts/margins.py``, ``scripts/root_locus.py`` and the scripts that reuse
them (``scripts/gain_map.py``, ``scripts/check_margins.py``): option names are
the keywords of :func:`symbolic.closed_loop` in kebab case (``--c-tau``,
``--servo-period``, ...), SI units, and any option not given takes
:func:`models.params.paper_design` ``(task, user)``.  Library ``ValueError``
messages are turned into ``parser.error`` calls naming the option (exit code
2, one error line).  JSON output uses ``null`` for infinite or undefined
numbers.  Files go through :mod:`analysis.io` (checked paths, atomic
writes, complete output sets).

Every script parses with :class:`Parser` (one-line errors; ``-1e-3`` is a
value, not an option) and runs its ``main`` under :func:`run_main`
(Ctrl-C: one line, exit 130; SIGTERM: one line, exit 143; temporary files
and staging folders removed; glibc's freed heap kept in the process,
:mod:`analysis.heap`).  Long programs take ``--no-progress``
(:func:`add_progress_option`): a tqdm bar on stderr, shown only when
stderr is a terminal, with the summary lines printed through :func:`say`
so they never land on the bar's line.  Worker processes come from
:func:`worker_pool`: they ignore Ctrl-C, die with the parent
(``PR_SET_PDEATHSIG`` on Linux) and are killed when the parent leaves the
pool on an exception.

Typical use in a script::

    parser = build_parser("stable_kd.py", "Stable k_d intervals.", k_d=False)
    args = parser.parse_args(argv)
    task, user, kw = design_from_args(parser, args, k_d=False)
    result = call_or_exit(parser, stable_kd_intervals, task, user, **kw)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
import time

from models.params import ARM_KEYWORDS, CONTROLLER_KEYWORDS, USERS, paper_design

#: The operator's arm and the controller's own dynamics: options of every
#: design command (``--arm-mass`` .., ``--force-filter-hz`` ..).
_EXTRA_KEYWORDS = ARM_KEYWORDS + CONTROLLER_KEYWORDS

from .io import (  # noqa: F401  (re-exported: the scripts' one import place)
    OutputPathError,
    Terminated,
    atomic_savefig,
    atomic_write_text,
    dumps,
    handle_signals,
    json_safe,
)

__all__ = [
    "MODEL_OPTIONS",
    "TASK_HELP",
    "FIXTURE_PARAM_HELP",
    "add_task_arguments",
    "RANGE_KEYWORDS",
    "range_or_float",
    "add_model_options",
    "add_design_arguments",
    "build_parser",
    "model_keywords",
    "option_for",
    "name_option",
    "design_from_args",
    "task_from_args",
    "task_text",
    "task_json",
    "task_units_line",
    "call_or_exit",
    "designs_or_exit",
    "exit_main",
    "json_safe",
    "dumps",
    "atomic_write_text",
    "atomic_savefig",
    "Parser",
    "run_main",
    "add_progress_option",
    "progress_wanted",
    "progress_bar",
    "say",
    "worker_pool",
    "shared_counter",
    "counted_call",
    "shared_slots",
    "fill_slot",
    "read_slots",
    "out_or_exit",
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
    "force_filter_hz": "force low-pass cut-off f_c > 0 (Hz, first order, exact "
                       "zero-order hold; default: no filter)",
    "virtual_mass": "rendered mass m_v >= 0 of the admittance (kg; kg m^2 on the "
                    "cone; default 0: pure admittance)",
    "velocity_bandwidth_hz": "robot velocity-loop bandwidth f_v > 0 (Hz, first-order "
                             "lag 1/(2 pi f_v); default: ideal)",
}


def option_for(key):
    """``"--servo-delay"`` for ``"servo_delay"``; None for other names."""
    return "--" + key.replace("_", "-") if key in MODEL_OPTIONS + _EXTRA_KEYWORDS + (
        "task", "user") else None


#: Keywords that take a range ``LO:HI`` where a command accepts operator boxes.
RANGE_KEYWORDS = ("arm_mass", "arm_damping", "arm_stiffness", "human_gain", "human_delay")


def range_or_float(text):
    """``"0.5:3.0"`` -> ``(0.5, 3.0)``; a plain number -> float.

    >>> range_or_float("0.5:3"), range_or_float("2")
    ((0.5, 3.0), 2.0)
    """
    import argparse

    if ":" in text:
        parts = text.split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            return (float(parts[0]), float(parts[1]))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a number or a range LO:HI") from None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or a range LO:HI") \
            from None


def add_model_options(parser, k_d=True, arm=False, ranges=False):
    """Add ``--c``, ``--c-tau``, ... (``--k-d`` if ``k_d``; ``--arm-mass``,
    ``--arm-damping``, ``--arm-stiffness``, ``--lever-arm`` and the
    controller's ``--force-filter-hz``, ``--virtual-mass``,
    ``--velocity-bandwidth-hz`` if ``arm``), default None.  With ``ranges``
    the options of :data:`RANGE_KEYWORDS` also take ``LO:HI`` (an operator
    box, :mod:`analysis.robust`); ``ranges`` may also be a tuple of the
    keywords that take ``LO:HI`` (a design command's controller ranges)."""
    group = parser.add_argument_group(
        "model (SI units; default: models.params.paper_design(task, user))")
    range_keys = ranges if isinstance(ranges, tuple) else RANGE_KEYWORDS
    for key in MODEL_OPTIONS + (_EXTRA_KEYWORDS if arm else ()):
        if key == "k_d" and not k_d:
            continue
        rng = bool(ranges) and key in range_keys
        group.add_argument(option_for(key), dest=key,
                           type=range_or_float if rng else float, default=None,
                           metavar=key.upper(),
                           help=_HELP[key] + (("; or a range LO:HI (every operator in it)"
                                               if key in RANGE_KEYWORDS else
                                               "; or a range LO:HI (a design "
                                               "variable searched over it)")
                                              if rng else ""))
    return group


#: Help of ``--task`` (and of ``--fixture-param``) in every design command.
TASK_HELP = ("rcm (the paper's cone, section IV) or path (section V); or a "
             "fixture: a built-in name (line, plane, circle, sphere, point, cone, "
             "sine; parameters with --fixture-param) or module:attribute for your "
             "own (a dotted module on the Python path, or a file my_fixture.py:Name)")
FIXTURE_PARAM_HELP = ("a parameter of the fixture named by --task, KEY=VALUE "
                      "(repeatable; a comma makes a vector: center=0,0.01)")


def add_task_arguments(parser, *, required=True):
    """``--task`` (a paper task or a fixture) and ``--fixture-param``."""
    parser.add_argument("--task", required=required, metavar="TASK", help=TASK_HELP)
    parser.add_argument("--fixture-param", action="append", default=[],
                        dest="fixture_param", metavar="KEY=VALUE",
                        help=FIXTURE_PARAM_HELP)


def add_design_arguments(parser, *, k_d=False, json_help=None, ranges=False):
    """``--task``, ``--user`` (required), the model options and ``--json``."""
    add_task_arguments(parser)
    parser.add_argument("--user", required=True, choices=USERS,
                        help="perfect (autonomous) or human (operator model)")
    add_model_options(parser, k_d=k_d, arm=True, ranges=ranges)
    parser.add_argument("--json", action="store_true",
                        help=json_help or "print one JSON object on stdout "
                        "(infinite or undefined numbers are null)")


def build_parser(prog, description, *, k_d=False, json_help=None, epilog=None,
                 ranges=False):
    """An :class:`argparse.ArgumentParser` with :func:`add_design_arguments`."""
    parser = Parser(prog=prog, description=description, epilog=epilog)
    add_design_arguments(parser, k_d=k_d, json_help=json_help, ranges=ranges)
    return parser


def model_keywords(args):
    """The model keywords given on the command line (None dropped)."""
    return {k: getattr(args, k) for k in MODEL_OPTIONS + _EXTRA_KEYWORDS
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
        for k in sorted(MODEL_OPTIONS + _EXTRA_KEYWORDS, key=len, reverse=True):
            if f"{k}=" in msg:
                opt = option_for(k)
                break
    return f"{opt}: {msg}" if opt else msg


def task_from_args(parser, args):
    """The task of ``--task`` and ``--fixture-param``: ``"rcm"``, ``"path"``
    or a :class:`models.fixtures.Fixture`; a bad name or parameter exits 2
    naming the option."""
    from models.fixtures.registry import PAPER_TASKS, parse_fixture_params, resolve_fixture

    items = getattr(args, "fixture_param", None) or []
    try:
        params = parse_fixture_params(items)
    except ValueError as exc:
        parser.error(str(exc))
    if args.task in PAPER_TASKS:
        if params:
            parser.error(f"--fixture-param {items[0]!r}: --task {args.task} is the "
                         "paper's design and takes no parameters (use --task "
                         f"{'cone' if args.task == 'rcm' else 'sine'} for the fixture "
                         "with parameters)")
        return args.task
    try:
        return resolve_fixture(args.task, params)
    except ValueError as exc:
        parser.error(f"--task: {' '.join(str(exc).split())}")


def task_text(task):
    """``"rcm"``, ``"path"`` or ``"fixture NAME"`` for printouts."""
    return task if isinstance(task, str) else f"fixture {task.name}"


def _units(task):
    from models.fixtures.registry import task_family

    if task_family(task) == "rcm":
        return dict(error="rad", force="N m", human_gain="N m/rad", c="rad/(N m s)",
                    error_scale="per rad", motion="rotation")
    return dict(error="m", force="N", human_gain="N/m", c="m/(N s)",
                error_scale="per m", motion="translation")


def task_json(task):
    """JSON of a task: the name, and for a fixture its description and units."""
    if isinstance(task, str):
        return task
    from analysis.coupled import is_coupled

    from symbolic.fixture_derive import frozen_note

    return {"fixture": task.name, "repr": repr(task), "n": task.n, "m": task.m,
            "coupled": bool(is_coupled(task)), "units": _units(task),
            "frozen_model": frozen_note(task) or None}


def task_units_line(task):
    """One printout line for a fixture (its units and copies), or None."""
    if isinstance(task, str):
        return None
    u = _units(task)
    from analysis.coupled import is_coupled

    copies = "one scalar loop" if task.m == 1 else (
        f"a coupled {task.m} x {task.m} loop (its error components couple: the "
        "results are of the whole m x m loop)" if is_coupled(task) else
        f"{task.m} decoupled copies of one scalar loop (each has these results)")
    from symbolic.fixture_derive import frozen_note

    frozen = frozen_note(task)
    return (f"fixture {task.name} ({task!r}): {u['motion']}, error in {u['error']}, "
            f"force in {u['force']}, human_gain in {u['human_gain']}, c in {u['c']}; "
            f"{copies}" + (f"\n  {frozen}" if frozen else ""))


def design_from_args(parser, args, *, k_d=False):
    """``(task, user, keywords)``: defaults filled and values validated.

    ``task`` is ``"rcm"``, ``"path"`` or the fixture of ``--task`` and
    ``--fixture-param`` (:func:`task_from_args`).  Every keyword not given
    takes :func:`models.params.paper_design` (of the fixture's family); the
    full set is validated by building the plant once, and a ``ValueError``
    becomes ``parser.error`` naming the option.
    """
    import symbolic

    task, user = task_from_args(parser, args), args.user
    kw = paper_design(task, user)
    kw.update(model_keywords(args))
    from .coupled import check_plant, is_coupled

    try:
        ranges = {k: v for k, v in kw.items() if isinstance(v, tuple)}
        if is_coupled(task, user):  # its m x m loop (analysis.coupled)
            check_plant(task, user, **kw)
        elif ranges:  # an operator box: check the ranges, then both corners
            from .robust import split_box

            split_box(ranges)
            for end in (0, 1):
                symbolic.plant_arrays(task, user, **{**kw, **{k: v[end] for k, v in
                                                             ranges.items()}})
        else:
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


# ------------------------------------------------------------------ parsing
#: A negative number as argparse should read it: a value, not an option
#: (argparse's own pattern misses exponents and inf: ``-1e-3``, ``-inf``),
#: also as the low end of a range ``-1:5`` (then refused by the range check,
#: naming the option and the allowed range, not "expected one argument").
_NUM = r"(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf|infinity|nan"
_NEGATIVE_NUMBER = re.compile(rf"^-({_NUM})(:-?({_NUM}))?$", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """:class:`argparse.ArgumentParser` for the scripts.

    * errors are one line, ``prog: error: <message> (see --help)``, exit 2
      (argparse prints the whole usage block first);
    * ``--k-d -1e-3`` gives ``-1e-3`` to ``--k-d`` (argparse reads a
      negative number with an exponent as an unknown option and reports a
      missing argument).

    >>> p = Parser(prog="x")
    >>> _ = p.add_argument("--k-d", type=float)
    >>> p.parse_args(["--k-d", "-1e-3"]).k_d
    -0.001
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message):
        msg = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {msg} (see --help)\n")


def designs_or_exit(parser, path, names, option):
    """The designs of the TOML file ``path`` (:func:`analysis.gate.load_designs`),
    those named in ``names`` if given; a bad file or an unknown name is a
    one-line usage error (exit 2) naming ``path`` or ``option``."""
    from .gate import DesignFileError, load_designs

    try:
        designs = load_designs(path).designs
    except DesignFileError as exc:
        parser.error(" ".join(str(exc).split()) or type(exc).__name__)
    if names:
        known = [d.name for d in designs]
        for name in names:
            if name not in known:
                parser.error(f"{option}: {name!r} is not a design of {path} "
                             f"(designs: {', '.join(map(repr, known))})")
        designs = [d for d in designs if d.name in names]
    return designs


def out_or_exit(parser, check, *args, **kwargs):
    """``check(*args, **kwargs)`` (an :mod:`analysis.io` path check or
    :class:`analysis.io.OutputSet`); an :class:`~analysis.io.OutputPathError`
    exits 2 with its one-line message."""
    try:
        return check(*args, **kwargs)
    except OutputPathError as exc:
        parser.error(str(exc))


# ------------------------------------------------------------ running main
def _end_bars():
    """Close every tqdm bar of this process (the cursor back at column 0)."""
    tq = sys.modules.get("tqdm")
    if tq is None:
        return
    for bar in list(getattr(tq.tqdm, "_instances", ())):
        with contextlib.suppress(Exception):
            bar.close()


def _signal_in_chain(exc):
    """The KeyboardInterrupt or Terminated that ``exc`` is or was raised
    during (its ``__cause__`` / ``__context__`` chain), or None."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (KeyboardInterrupt, Terminated)):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


_SIGNAL_CODES = (130, 143)  # SIGINT, SIGTERM: 128 + signal number


def run_main(main, prog=None, keep_heap=True):
    """Run ``main()`` for ``sys.exit``: signals become one line and an exit code.

    Under :func:`analysis.io.handle_signals`: Ctrl-C (SIGINT) prints
    ``prog: interrupted`` and returns 130, SIGTERM ``prog: terminated``
    and 143; in both cases the ``finally`` blocks have run (temporary
    files and uncommitted output sets removed, worker processes killed).
    A closed stdout (``| head``) returns 141 without a traceback.

    ``keep_heap``: first the programs' allocator setting,
    :func:`analysis.heap.keep_freed_heap` (glibc keeps up to 64 MB of freed
    heap instead of trimming it after every map; ``VFSTAB_KEEP_HEAP=0``
    turns it off).  A program, never a library function, makes it: it is
    process-wide.  ``False`` leaves it to ``main`` (``scripts/bench.py``
    measures glibc's defaults first).
    """
    prog = prog or os.path.basename(sys.argv[0])
    if keep_heap:
        from .heap import keep_freed_heap

        keep_freed_heap()
    try:
        with handle_signals():
            return main()
    except BrokenPipeError:
        with contextlib.suppress(OSError):
            fd = os.open(os.devnull, os.O_WRONLY)
            os.dup2(fd, sys.stdout.fileno())
        return 141
    except BaseException as exc:
        # a signal can also arrive inside an import done on first use (a
        # C extension's initialisation then fails with an ImportError whose
        # context is the KeyboardInterrupt): the signal is what happened
        sig = None if isinstance(exc, SystemExit) else _signal_in_chain(exc)
        if sig is None:
            raise
        _end_bars()
        if isinstance(sig, KeyboardInterrupt):
            sys.stderr.write(f"{prog}: interrupted (SIGINT); exit 130\n")
            return 130
        sys.stderr.write(f"{prog}: terminated (signal {sig.signum}); "
                         f"exit {128 + sig.signum}\n")
        return 128 + sig.signum



def exit_main(main, prog=None, keep_heap=True):
    """``sys.exit(run_main(main, prog, keep_heap))``, without interpreter
    finalisation after a signal.

    After SIGINT or SIGTERM the clean-up has already run in ``main``'s
    ``finally`` blocks (temporary files removed, workers killed) and the
    one-line message is written; the exit then skips the interpreter's
    finalisation (``os._exit`` after flushing stdout and stderr), in which
    a pool's leftover daemon thread could abort the process (seen once:
    ``reproduce_paper.py`` printed its line, then died with "Fatal Python
    error: PyThreadState_Get", exit -6 instead of 130).  Any other exit is
    ``sys.exit``'s.
    """
    code = run_main(main, prog, keep_heap)
    if code in _SIGNAL_CODES:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)
    sys.exit(code)

# ----------------------------------------------------------------- progress
def add_progress_option(parser):
    """``--no-progress`` (the one progress convention of the scripts)."""
    parser.add_argument("--no-progress", action="store_true", dest="no_progress",
                        help="no progress bar (there is none either when stderr "
                             "is not a terminal)")


def progress_wanted(args):
    """A bar on stderr: not ``--no-progress`` and stderr is a terminal."""
    if getattr(args, "no_progress", False):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def progress_bar(enabled, **kwargs):
    """A tqdm bar on stderr (disabled unless ``enabled``), cleared when closed."""
    from tqdm import tqdm

    kwargs.setdefault("leave", False)
    kwargs.setdefault("dynamic_ncols", True)
    return tqdm(file=sys.stderr, disable=not enabled, **kwargs)


def say(line="", file=None):
    """Print one line, above any progress bar of this process."""
    tq = sys.modules.get("tqdm")
    file = sys.stdout if file is None else file
    if tq is not None and getattr(tq.tqdm, "_instances", None):
        tq.tqdm.write(line, file=file)
        file.flush()
    else:
        print(line, file=file, flush=True)


# ----------------------------------------------------------------- workers
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent):
    """Ask Linux to SIGKILL this process when its parent dies."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _mp_context():
    import multiprocessing as mp

    return mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")


_COUNTER = None  # in a worker: the pool's shared progress counter


def shared_counter():
    """A process-shared integer for :func:`worker_pool` ``(counter=...)``."""
    return _mp_context().Value("q", 0)


def _add_to_counter(n):
    with _COUNTER.get_lock():
        _COUNTER.value += int(n)


def counted_call(func, *args, **kwargs):
    """``(func(*args, progress=..., **kwargs), seconds)`` in a worker.

    ``progress`` adds to the pool's shared counter (``worker_pool(counter=
    ...)``; the parent draws one bar from it); without a counter it is None.
    """
    t0 = time.perf_counter()
    progress = _add_to_counter if _COUNTER is not None else None
    out = func(*args, progress=progress, **kwargs)
    return out, time.perf_counter() - t0


_SLOTS = None  # in a worker: the pool's shared result slots


def shared_slots(n, width):
    """``n`` process-shared slots of ``width`` floats each, for
    :func:`worker_pool` ``(slots=...)``: a task fills slot ``i`` with
    :func:`fill_slot` while it still runs, the parent reads the slots with
    :func:`read_slots` (a value a task has before its result: a map's
    colour range before its boundary, ``scripts/gain_map.py``)."""
    slots = _mp_context().Array("d", 1 + n * (width + 1))
    slots[0] = width
    return slots


def fill_slot(i, func, *args):
    """In a worker: slot ``i`` of the pool's :func:`shared_slots` set to
    ``func(*args)`` (``width`` floats, or ``None``)."""
    if _SLOTS is None:
        raise RuntimeError("fill_slot: not in a worker_pool(slots=...) worker")
    values = func(*args)
    width = int(_SLOTS[0])
    base = 1 + i * (width + 1)
    with _SLOTS.get_lock():
        if values is None:
            _SLOTS[base] = 2.0
        else:
            if len(values) != width:
                raise ValueError(f"fill_slot: {len(values)} values for a slot of {width}")
            _SLOTS[base + 1:base + 1 + width] = [float(v) for v in values]
            _SLOTS[base] = 1.0


def read_slots(slots):
    """Every slot of ``slots`` (:func:`shared_slots`): ``False`` (not filled
    yet), ``None`` (filled with None) or the tuple of its floats."""
    with slots.get_lock():
        raw = list(slots)
    width = int(raw[0])
    out = []
    for base in range(1, len(raw), width + 1):
        state = raw[base]
        out.append(False if state == 0.0 else None if state == 2.0 else
                   tuple(raw[base + 1:base + 1 + width]))
    return out


def _worker_start(parent, counter, initializer, initargs, slots=None):
    global _COUNTER, _SLOTS
    _COUNTER = counter
    _SLOTS = slots
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent handles Ctrl-C
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # die at once when told
    _die_with_parent(parent)
    if initializer is not None:
        initializer(*initargs)


@contextlib.contextmanager
def worker_pool(workers, initializer=None, initargs=(), *, counter=None, slots=None):
    """A :class:`~concurrent.futures.ProcessPoolExecutor` whose workers die with us.

    Workers (forked on Linux) ignore SIGINT, take SIGTERM's default action
    and get ``PR_SET_PDEATHSIG = SIGKILL``; when the ``with`` block exits
    on an exception (Ctrl-C, :class:`~analysis.io.Terminated`, an error)
    they are killed and joined before the exception goes on.  Workers
    should compute and return results; the parent writes the files.
    ``counter`` (:func:`shared_counter`) is what :func:`counted_call` adds
    the workers' progress to; ``slots`` (:func:`shared_slots`) what
    :func:`fill_slot` fills.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    before = {p.pid for p in mp.active_children()}
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(),
                               initializer=_worker_start,
                               initargs=(os.getpid(), counter, initializer,
                                         tuple(initargs), slots))
    ok = False
    try:
        yield pool
        ok = True
    finally:
        if ok:
            pool.shutdown(wait=True)
        else:
            mine = [p for p in mp.active_children() if p.pid not in before]
            for p in mine:
                with contextlib.suppress(Exception):
                    p.kill()
            pool.shutdown(wait=False, cancel_futures=True)
            for p in mine:
                with contextlib.suppress(Exception):
                    p.join(timeout=5)
