"""Root locus of the fixture loop in ``k_d``.

The closed-loop poles of :func:`symbolic.closed_loop` as ``k_d`` runs over
``[0, 1)``, computed with :func:`control.root_locus_map` on the fixture loop
at ``g = 1`` (``k_d = 1/2``) over the gains ``g = k_d / (1 - k_d)``: the
poles of ``1 + g L_1(z)``.  python-control's default gain grid is too coarse
to locate unit-circle crossings, so the ``k_d`` grid is a uniform grid
refined geometrically (down to 1e-9) around every crossing that
:func:`analysis.stability.stable_kd_intervals` finds, and contains the
crossings themselves.

python-control computes the loci as roots of ``den + g num`` of the transfer
function; for high-order loops (the human's 45-tick delay line) those roots
are inaccurate (errors of 1e-3 to 1e-1 were measured for the paper's
cooperative designs).  Every locus is therefore compared with the
eigenvalues of the plant; when the difference exceeds 1e-6 the eigenvalues,
ordered for continuity along the grid, replace python-control's loci, and
``method`` says so.

python-control's polynomials overflow at extreme loop gains (``c`` or
``human_gain`` many orders above the paper's): the eigenvalues are used
then, and ``method`` says so.  The grid has at most :data:`MAX_POINTS`
uniform points.

Plotting is separate (:func:`plot_root_locus`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._common import _g_from_kd, _spectral_radius
from .stability import StabilityWarning, _design, _plant, stable_kd_intervals

__all__ = ["RootLocus", "kd_root_locus", "plot_root_locus", "MAX_POINTS", "BoxRootLocus",
           "box_root_locus", "plot_box_root_locus", "MAX_BOX_LOCI"]

#: Largest ``n`` (uniform grid points) of :func:`kd_root_locus`: a ``k_d``
#: step of 1e-4, ten points per pixel of the 720-pixel figure of
#: ``scripts/root_locus.py``.  The work is ``n`` eigenvalue problems of the
#: loop's order (``O(n_states^3)`` each, up to 600 states) plus as many
#: assignment problems; 10 000 points of the paper's 12-state designs take a
#: few seconds, ``n = 10**7`` would take hours and gigabytes.
MAX_POINTS = 10_000

#: Largest accepted distance between python-control's loci and eigenvalues.
_POLE_TOL = 1e-6


@dataclass(frozen=True)
class RootLocus:
    """Closed-loop poles along a ``k_d`` grid.

    Attributes
    ----------
    k_d : ndarray (m,)
        The grid, sorted, in ``[0, 1)``.
    gains : ndarray (m,)
        ``g = k_d / (1 - k_d)``, the gain on the fixture loop at ``k_d = 1/2``.
    poles : ndarray (m, n) complex
        Closed-loop poles (z-plane), columns continuous along the grid.
    stable : ndarray (m,) bool
        Spectral radius < 1 at each grid point, by eigenvalues (not proved
        point by point: the colouring of the locus; the proved verdicts are
        the exact set's, :func:`analysis.stability.stable_kd_intervals` and
        its ``proved_piece``).
    crossings : tuple of (float, complex)
        ``(k_d, z)``: a pole on the unit circle (``z`` in the upper half
        plane; its conjugate is one too).
    dt : float
        Sampling time (s).
    method : str
        ``"control.root_locus_map"`` or ``"eigvals"`` (when python-control's
        loci were off by more than 1e-6).
    control_max_error : float
        Largest distance of python-control's loci from the eigenvalues.
    design : dict
        The fixed keywords (``task``, ``user`` included).
    """

    k_d: np.ndarray
    gains: np.ndarray
    poles: np.ndarray
    stable: np.ndarray
    crossings: tuple
    dt: float
    method: str
    control_max_error: float
    design: dict = field(default_factory=dict, compare=False)


def _crossing_label(locus, k_c):
    """A crossing's ``k_d`` to 6 digits, rounded into the stable side.

    Where the locus is stable just below the crossing and not above it (the
    upper end of a stable piece) the label is rounded down, in the reverse
    case up (:func:`analysis.stability.results.format_end`), so that it
    never reads outside the stable set; otherwise to nearest.  The sides
    are the locus' own eigenvalue verdicts at the nearest grid points more
    than 1e-9 away.
    """
    from .stability.results import format_end

    k = np.asarray(locus.k_d, dtype=float)
    s = np.asarray(locus.stable, dtype=bool)
    below, above = s[k < k_c - 1e-9], s[k > k_c + 1e-9]
    st_below = bool(below[-1]) if below.size else False
    st_above = bool(above[0]) if above.size else False
    if st_below and not st_above:
        return format_end(k_c, ".6g", "hi")
    if st_above and not st_below:
        return format_end(k_c, ".6g", "lo")
    return f"{k_c:.6g}"


#: Gains that :func:`plot_root_locus` labels by default or the scripts ask for;
#: the default grid contains them, so their labels sit on computed poles.
_LABEL_GRID = (0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.9, 0.98, 0.99)


def _default_grid(crossings, n):
    top = 0.999
    if crossings:
        top = max(top, max(crossings) + 0.5 * (1.0 - max(crossings)))
    top = min(top, 1.0 - 1e-6)
    grid = [np.linspace(0.0, top, n), [v for v in _LABEL_GRID if v < top]]
    for c in crossings:
        d = np.geomspace(1e-9, 1e-2, 15)
        grid += [c - d, c + d, [c]]
    k = np.unique(np.concatenate(grid))
    return k[(k >= 0.0) & (k < 1.0)]


def _continuous_order(P):
    """Reorder the columns of each row of ``P`` to follow the previous row."""
    from scipy.optimize import linear_sum_assignment

    out = P.copy()
    for i in range(1, P.shape[0]):
        cost = np.abs(out[i - 1][:, None] - P[i][None, :])
        _, col = linear_sum_assignment(cost)
        out[i] = P[i][col]
    return out


def kd_root_locus(task, user, *, k_d=None, n=400, **params):
    """Closed-loop poles as ``k_d`` runs over ``[0, 1)``.

    Parameters
    ----------
    task, user : str
        As for :func:`analysis.stability.stable_kd_intervals`.
    k_d : array_like, optional
        The grid; default ``n`` uniform points up to 0.999 (or past the
        last crossing) refined around each crossing.  Crossings are added
        to a given grid too.
    n : int, optional
        Points of the uniform part of the default grid, in ``[2,``
        :data:`MAX_POINTS` ``]``.
    **params
        The other keywords of :func:`symbolic.closed_loop`; defaults from
        :func:`models.params.paper_design`.

    Returns
    -------
    RootLocus

    Examples
    --------
    >>> rl = kd_root_locus("rcm", "perfect", n=50)
    >>> [(round(k, 6), complex(round(z.real, 6), round(z.imag, 6))) for k, z in rl.crossings]
    [(0.996678, (0.5+0.866025j))]
    >>> rl.method, bool(rl.stable[1]), bool(rl.stable[-1])
    ('control.root_locus_map', True, False)
    """
    import control
    import symbolic

    from models._checks import check_int, real_array

    design = _design(task, user, params, func="kd_root_locus", exclude=("k_d",))
    n = check_int(n, "n", 2, MAX_POINTS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        sset = stable_kd_intervals(task, user, **design)
    cross_kd = [c.value for c in sset.crossings]
    if k_d is None:
        grid = _default_grid(cross_kd, n)
    else:
        grid = real_array(k_d, "k_d").ravel()
        if grid.size > MAX_POINTS:
            raise ValueError(f"k_d has {grid.size} values (allowed: at most "
                             f"{MAX_POINTS}, analysis.rootlocus.MAX_POINTS)")
        if grid.size == 0 or np.any(~np.isfinite(grid)) or np.any((grid < 0) | (grid >= 1)):
            raise ValueError(f"k_d={k_d!r} must be values in [0, 1)")
        grid = np.unique(np.concatenate([grid, cross_kd]))
    gains = _g_from_kd(grid)
    from .coupled import is_coupled

    P = None  # a coupled m x m loop: python-control's root locus is SISO, eigvals
    if not is_coupled(task, user):
        loop1 = symbolic.fixture_loop(task, user, k_d=0.5, **design)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with np.errstate(all="ignore"):
                try:
                    P = np.asarray(control.root_locus_map(loop1, gains=gains).loci)
                except (np.linalg.LinAlgError, ValueError, OverflowError):
                    P = None  # its transfer-function polynomials overflowed
    lam = np.linalg.eigvals(_plant(task, user, design, k_d=grid).A)
    if P is not None and P.shape == lam.shape:
        err = float(np.max(np.min(np.abs(P[:, :, None] - lam[:, None, :]), axis=2)))
        err = max(err, float(np.max(np.min(np.abs(lam[:, :, None] - P[:, None, :]), axis=2))))
    else:
        err = math.inf
    if err <= _POLE_TOL:
        poles, method = P, "control.root_locus_map"
    else:
        poles, method = _continuous_order(lam), "eigvals"
    stable = _spectral_radius(_plant(task, user, design, k_d=grid).A) < 1.0
    crossings = tuple((c.value, c.z) for c in sset.crossings)
    return RootLocus(k_d=grid, gains=gains, poles=poles, stable=stable,
                     crossings=crossings, dt=sset.dt, method=method,
                     control_max_error=err,
                     design=dict(task=task, user=user, **design))


def plot_root_locus(locus, ax=None, *, labels=(0.05, 0.1, 0.2, 0.5, 0.9, 0.99),
                    lim=1.6):
    """Draw a :class:`RootLocus` in the z-plane.

    Parameters
    ----------
    locus : RootLocus
    ax : matplotlib.axes.Axes, optional
        Default: a new figure's axes (``matplotlib.pyplot.subplots``).
    labels : sequence of float, optional
        ``k_d`` values to label on the locus (on the pole of largest modulus;
        a value off the grid is interpolated between the two grid points
        around it, the default grid of :func:`kd_root_locus` contains these
        and 0.15, 0.3, 0.98; skipped when that pole is off the view or on a
        crossing).  Labels are offset to avoid each
        other and the loci.
    lim : float, optional
        Half-width of the square view (poles run off to infinity as
        ``k_d -> 1``).

    Returns
    -------
    dict
        The artists: ``"circle"``, ``"loci"`` (list of lines),
        ``"open_loop"`` (k_d = 0 poles), ``"crossings"``, ``"labels"``
        (list of annotations).
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 6))
    t = np.linspace(0, 2 * np.pi, 721)
    circle, = ax.plot(np.cos(t), np.sin(t), color="0.5", lw=1, ls="--",
                      label="unit circle")
    P = locus.poles
    loci = []
    for j in range(P.shape[1]):
        line, = ax.plot(P[:, j].real, P[:, j].imag, lw=1.2, color="C0",
                        label="closed-loop poles" if j == 0 else None)
        loci.append(line)
    open_loop = ax.scatter(P[0].real, P[0].imag, marker="x", color="k", zorder=3,
                           label=f"k_d = {locus.k_d[0]:g}")
    cz = np.array([z for _, z in locus.crossings], dtype=complex)
    cz = np.concatenate([cz, np.conj(cz)])
    crossings = ax.scatter(cz.real, cz.imag, marker="o", facecolor="none",
                           edgecolor="C3", s=60, zorder=4, label="unit-circle crossing")
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    texts = []
    placer = _LabelPlacer(ax, P, marks=cz)
    for k_c, z in locus.crossings:
        texts.append(placer.annotate(f"k_d={_crossing_label(locus, k_c)}", z, color="C3"))
    # values whose poles fall within a few points of each other share one label
    groups = []
    for val in sorted(labels):
        z = _pole_at(locus, val)
        if z is None or abs(z) > lim:  # outside the grid, or off the view
            continue
        if any(placer.distance(z, c) < 8.0 for c in cz):  # on a crossing: its label
            continue
        if groups and placer.distance(groups[-1][1], z) < 8.0:
            groups[-1][0].append(val)
        else:
            groups.append(([val], z))
    for vals, z in groups:
        ax.plot([z.real], [z.imag], ".", color="C1")
        text = f"{vals[0]:g}" if len(vals) == 1 else f"{vals[0]:g}-{vals[-1]:g}"
        texts.append(placer.annotate(text, z, color="C1"))
    d = locus.design
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    task = d.get("task", "")
    task = task if isinstance(task, str) else f"fixture {task.name}"
    ax.set_title(f"root locus in k_d: {task}/{d.get('user', '')} "
                 f"(dt = {locus.dt * 1e3:.3g} ms)")
    ax.legend(loc="lower left", fontsize=8)
    return {"circle": circle, "loci": loci, "open_loop": open_loop,
            "crossings": crossings, "labels": texts}


def _pole_at(locus, val):
    """The dominant pole at ``k_d = val``: a grid point's when ``val`` is on
    the grid (the default grid holds the usual label values), else
    interpolated linearly between the two grid points around it (the loci
    are continuously ordered); None outside the grid."""
    k = locus.k_d
    if not (k[0] <= val <= k[-1]):
        return None
    on = np.nonzero(np.abs(k - val) <= 1e-12)[0]
    if on.size:
        P = locus.poles[int(on[0])]
        return complex(P[int(np.argmax(np.abs(P)))])
    i = int(np.clip(np.searchsorted(k, val) - 1, 0, k.size - 2))
    j = int(np.argmax(np.abs(locus.poles[i])))
    w = 0.0 if k[i + 1] == k[i] else (val - k[i]) / (k[i + 1] - k[i])
    return complex((1 - w) * locus.poles[i][j] + w * locus.poles[i + 1][j])


class _LabelPlacer:
    """Put each annotation at the candidate offset that overlaps the fewest
    earlier labels and locus points (boxes estimated in points from the
    font size, without drawing)."""

    _OFFSETS = ((6, 6), (6, -14), (-8, 8), (-8, -14), (10, -4), (-10, -4),
                (6, 16), (6, -24), (-8, 18), (-8, -26))

    def __init__(self, ax, poles, fontsize=8, marks=()):
        self.ax, self.fs = ax, fontsize
        fig = ax.figure
        ax.apply_aspect()                # the box the equal aspect will draw
        self.scale = 72.0 / fig.dpi      # display pixels -> points
        pts = np.asarray(poles).ravel()
        pts = pts[np.isfinite(pts)]
        self.curve = self._pt(pts)
        self.marks = self._pt(np.asarray(marks, dtype=complex).ravel())
        self.boxes = []

    def _pt(self, z):
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        return self.ax.transData.transform(np.c_[z.real, z.imag]) * self.scale

    def distance(self, z1, z2):
        """Distance of two points of the plane on the figure (points)."""
        a, b = self._pt([z1, z2])
        return float(np.hypot(*(a - b)))

    def _box(self, xy, off, text):
        w, h = 0.6 * self.fs * len(text), self.fs
        x0 = xy[0] + off[0] - (w if off[0] < 0 else 0.0)
        y0 = xy[1] + off[1]
        return (x0, y0, x0 + w, y0 + h)

    def annotate(self, text, z, color):
        xy = self._pt(z)[0]

        def inside(c, b, pad=0.0):
            return np.count_nonzero((c[:, 0] > b[0] - pad) & (c[:, 0] < b[2] + pad)
                                    & (c[:, 1] > b[1] - pad) & (c[:, 1] < b[3] + pad))

        def cost(b):
            n = sum(not (b[2] < o[0] or o[2] < b[0] or b[3] < o[1] or o[3] < b[1])
                    for o in self.boxes)
            return 100 * n + 50 * inside(self.marks, b, pad=5.0) + inside(self.curve, b)

        best = min(self._OFFSETS, key=lambda o: cost(self._box(xy, o, text)))
        self.boxes.append(self._box(xy, best, text))
        self.marks = np.vstack([self.marks, xy[None, :]])
        return self.ax.annotate(text, (z.real, z.imag), xytext=best,
                                textcoords="offset points", color=color,
                                fontsize=self.fs,
                                ha="right" if best[0] < 0 else "left")


# --------------------------------------------------------------------------
# an operator box: the loci of its vertices and worst operators
# --------------------------------------------------------------------------
#: Most loci :func:`box_root_locus` draws (vertices, delay ends and worst operators).
MAX_BOX_LOCI = 16


@dataclass(frozen=True)
class BoxRootLocus:
    """Root loci of the operators that bound an impedance box.

    A root locus is a curve of one system; over a box of operators the poles
    fill a region that no finite family of loci bounds (a vertex's locus is
    not the edge of the region).  What is drawn is the loci of the box's
    vertices (the two ends of a ``human_delay`` range) and of the operators
    that set the ends of the robust ``k_d`` set, beside that set: where the
    first pole of the worst operator leaves the unit disc is the robust
    boundary.

    Attributes
    ----------
    loci : tuple of (str, dict, RootLocus)
        ``(role, operator, locus)``; ``role`` is ``"vertex"``, ``"sets k_d =
        ..."`` (a vertex that sets an end of the robust set) or ``"worst,
        sets k_d = ..."`` (an operator inside the box that does); those come
        last.
    stable_set : analysis.stability.StableSet
        The ``k_d`` set stable for every operator in the box
        (:func:`analysis.robust.robust_stable_kd`).
    certified : bool
        ``stable_set.certified`` (Edge Theorem at the tick rate, branch and
        bound on the lifted loop; False for a set of sampled operators or
        with sub-boxes left undecided).
    note : str
    design : dict
        The fixed keywords and the box.
    """

    loci: tuple
    stable_set: object
    certified: bool
    note: str
    design: dict = field(default_factory=dict, compare=False)

    def to_dict(self):
        """JSON-ready summary (crossings of every locus, the robust set)."""
        s = self.stable_set.to_dict()
        return {"certified": self.certified, "note": self.note,
                "stable_set": {k: s[k] for k in ("intervals", "method", "certified", "box",
                                                 "worst", "note") if k in s},
                "loci": [{"role": role, "operator": op, "method": rl.method,
                          "n_points": int(rl.k_d.size),
                          "crossings": [[k, [z.real, z.imag]] for k, z in rl.crossings]}
                         for role, op, rl in self.loci]}


def box_root_locus(task, user, *, n=400, **params):
    """Root loci of the vertices and worst operators of an operator box.

    Parameters
    ----------
    task, user : str
        As for :func:`kd_root_locus` (``user="human"``).
    n : int, optional
        Uniform points of each locus' grid (:func:`kd_root_locus`).
    **params
        Its keywords; those of :data:`analysis.robust.BOX_KEYWORDS` may be
        ranges ``(lo, hi)``, at least one must be.

    Returns
    -------
    BoxRootLocus

    Raises
    ------
    ValueError
        For no range, or a box with more than :data:`MAX_BOX_LOCI` loci to
        draw (fix some ranges).
    """
    import itertools

    from .robust import _AXES, _delay_values, robust_stable_kd, split_box

    fixed, box = split_box(params)
    if not box:
        raise ValueError(f"box_root_locus needs a range (lo, hi) of one of "
                         f"{_AXES + ('human_delay',)}; got none (use kd_root_locus)")
    design = _design(task, user, fixed, func="box_root_locus", exclude=("k_d",))
    axes = [a for a in _AXES if a in box]
    delays = _delay_values(design, box)
    delays = [delays[0], delays[-1]] if len(delays) > 1 else delays
    ops = [dict(zip(axes, c), **({} if d is None else {"human_delay": d}))
           for c in itertools.product(*(box[a] for a in axes)) for d in delays]
    if len(ops) > MAX_BOX_LOCI:
        raise ValueError(f"the box {box} has {len(ops)} vertices (allowed: at most "
                         f"{MAX_BOX_LOCI} loci, analysis.rootlocus.MAX_BOX_LOCI); give "
                         f"single values for some of {tuple(box)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StabilityWarning)
        s = robust_stable_kd(task, user, **fixed, **box)
    roles = [("vertex", op) for op in ops]
    for w in s.worst:  # the operators that set the robust set's ends: drawn last
        op = {k: float(v) for k, v in w["operator"].items()}
        tag = f"sets k_d = {w['k_d']:.6g}"
        same = [i for i, (_, o) in enumerate(roles) if o == op]
        if same:
            role = roles.pop(same[0])[0]
            roles.append((tag if role == "vertex" else f"{role}, {tag}", op))
        else:
            roles.append((f"worst, {tag}", op))
    loci = tuple((role, op, kd_root_locus(task, user, n=n, **{**fixed, **op}))
                 for role, op in roles[:MAX_BOX_LOCI + len(s.worst)])
    note = (f"loci of {len(ops)} vertices and {len(loci) - len(ops)} other operators that "
            f"set an end of the robust set; the "
            f"poles of the whole box fill a region these curves do not bound; the k_d set "
            f"stable for every operator: {s.describe()}")
    return BoxRootLocus(loci=loci, stable_set=s, certified=bool(s.certified), note=note,
                        design=dict(task=task, user=user, **design, **box))


def plot_box_root_locus(result, ax=None, *, lim=1.6):
    """Draw a :class:`BoxRootLocus`: one colour per operator, the unit
    circle, each locus' crossings, and the robust set in the title.

    Returns
    -------
    dict
        ``"loci"`` (one list of lines per operator), ``"crossings"``, ``"ax"``.
    """
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7, 7.5))
    t = np.linspace(0, 2 * np.pi, 721)
    ax.plot(np.cos(t), np.sin(t), color="0.5", lw=1, ls="--", label="unit circle")
    lines, marks = [], []
    for i, (role, op, rl) in enumerate(result.loci):
        color = f"C{i % 10}"
        worst = role != "vertex"
        label = ", ".join(f"{k}={v:g}" for k, v in op.items()) + (
            f" ({role})" if worst else "")
        ls = [ax.plot(rl.poles[:, j].real, rl.poles[:, j].imag, lw=2.0 if worst else 0.9,
                      ls="-" if worst else (0, (4, 1.5)) if i >= 10 else "-", color=color,
                      label=label if j == 0 else None)[0]
              for j in range(rl.poles.shape[1])]
        lines.append(ls)
        cz = np.array([z for _, z in rl.crossings], dtype=complex)
        cz = np.concatenate([cz, np.conj(cz)])
        marks.append(ax.scatter(cz.real, cz.imag, marker="o", facecolor="none",
                                edgecolor=color, s=70 if worst else 40, zorder=4))
        ax.scatter(rl.poles[0].real, rl.poles[0].imag, marker="x", color=color, s=18,
                   zorder=3)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    s = result.stable_set
    ivs = ", ".join(f"[{lo:.6g}, {hi:.6g})" for lo, hi in s.intervals) or "none"
    d = result.design
    ax.set_title(f"root loci in k_d of the box's vertices and worst operators: "
                 f"{d.get('task', '')}/{d.get('user', '')}\nstable for every operator: "
                 f"{ivs} ({'certified' if result.certified else 'NOT certified'}, "
                 f"{s.method}); x: k_d = 0, o: unit-circle crossing", fontsize=9)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=7,
              frameon=False)
    return {"loci": lines, "crossings": marks, "ax": ax}
