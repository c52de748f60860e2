"""Plots in the thesis's style: error in mm, field gradient in mT/m, the actuator limit drawn.

The functions take a :class:`~mrcontrol.single_run.SimulationResult` or a :class:`~mrcontrol.batch.BatchResult`
(one member is drawn, and for a batch the 5–95 % envelope of the error over the members is shaded) and
return a matplotlib ``Figure``; nothing is shown. Each takes ``ax=``: the matplotlib Axes to draw into
(a sequence, one per panel, for the figures of two or three panels), so a plot can go into a user's
own figure, and ``zoom=``: a window of time the gradient panel shows in an inset, sample by sample.
Each legend sits above its panel, outside the axes, so it covers no data and no limit line.
:func:`save_figure` writes a PNG whole or not at all.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.ticker import MaxNLocator

from ._format import num
from ._io import atomic_path
from .errors import ParameterError
from .metrics import tracking_error

if TYPE_CHECKING:
    from matplotlib.axis import Axis
    from matplotlib.figure import Figure

    from .batch import BatchResult
    from .scenario import Scenario
    from .single_run import SimulationResult

__all__ = ["Trace", "trace", "plot_error_and_gradient", "plot_trajectory_and_gradient", "plot_plane", "plot_run",
           "save_figure", "show_or_save", "panels", "literal_text", "wrapped_title", "plain_log_axis"]


class Trace(NamedTuple):
    """The arrays one plot needs (SI units)."""

    time: np.ndarray        #: (n_t,)
    p: np.ndarray           #: (n_axes, n_t)
    p_d: np.ndarray         #: (n_axes, n_t)
    u_sat: np.ndarray       #: (n_axes, n_t)
    scenario: Scenario
    band: np.ndarray | None = None     #: (2, n_t) 5 and 95 % of the error over a batch, m; or None


def trace(result: Any, member: int = 0) -> Trace:
    """A :class:`Trace` of a simulation result, or of one member of a batch result.

    Parameters
    ----------
    result : SimulationResult or BatchResult
        A run of :func:`mrcontrol.simulate`, or a batch of :func:`mrcontrol.simulate_batch`.
    member : int
        The batch member drawn (ignored for a single run).
    """
    if hasattr(result, "response"):
        from .single_run import signal
        r = result.response
        return Trace(r.time, signal(r, "p"), signal(r, "p_d"), signal(r, "u_sat"), result.scenario)
    s = result.signals
    e = tracking_error(s["p_d"], s["p"])                 # (B, n_t)
    band = np.nanpercentile(e, [5, 95], axis=0) if e.shape[0] > 1 else None
    return Trace(result.time, s["p"][:, member], s["p_d"][:, member], s["u_sat"][:, member],
                 result.scenarios[member], band)


def panels(ax: Axes | Sequence[Axes] | None, n: int, figsize: tuple[float, float]) -> tuple[Figure, list[Axes]]:
    """The figure and the ``n`` panels to draw into: a new figure (``ax=None``) or the user's Axes.

    Parameters
    ----------
    ax : matplotlib Axes, sequence of Axes, or None
        The user's ``n`` Axes, or None for a new figure of ``n`` panels side by side.
    n : int
        Panels needed.
    figsize : tuple of float
        Size of a new figure, inches.

    Returns
    -------
    (matplotlib.figure.Figure, list of Axes)

    Raises
    ------
    ParameterError
        If ``ax`` is not ``n`` Axes or None.
    """
    if ax is None:
        fig, axes = plt.subplots(1, n, figsize=figsize, constrained_layout=True)
        return fig, list(np.atleast_1d(axes))
    axes = [ax] if isinstance(ax, Axes) else list(np.ravel(np.asarray(ax, dtype=object)))
    if len(axes) != n or not all(isinstance(a, Axes) for a in axes):
        seq = " in a sequence" if n > 1 else ""
        raise ParameterError(f"ax = {ax!r}: must be {n} matplotlib Axes (one per panel){seq}, or None for a new figure")
    return axes[0].figure, axes


def _gradient_axis(ax, tr, zoom=None):
    u = tr.u_sat * 1e3
    for i, name in enumerate(tr.scenario.axes):
        ax.plot(tr.time, u[i], lw=0.9, label=f"∇B {name}" if len(tr.scenario.axes) > 1 else None)
    u_max = tr.scenario.actuator.u_max
    if u_max is not None:
        for s in (1, -1):
            ax.axhline(s * u_max * 1e3, color="k", ls="--", lw=1.0,
                       label=f"limit ±{u_max * 1e3:g} mT/m" if s == 1 else None)
    if u_max is not None or len(tr.scenario.axes) > 1:
        _legend_above(ax)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("field gradient (mT/m)")
    ax.grid(True, alpha=0.3)
    if zoom is not None:
        _zoom_inset(ax, tr.time, u, zoom)


def _legend_above(ax, fontsize=8):
    """The legend of ``ax`` above its top edge, outside the axes: it covers no data and no limit line.

    As many columns as fit the axes' width (one row when they all fit); constrained layout makes room
    for it under the figure's title.
    """
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    for ncols in range(len(handles), 0, -1):
        leg = ax.legend(handles, labels, loc="lower left", bbox_to_anchor=(0.0, 1.01), ncols=ncols,
                        fontsize=fontsize, frameon=False, borderaxespad=0.0, handlelength=1.8,
                        columnspacing=1.2)
        if ncols == 1 or leg.get_window_extent().width <= ax.bbox.width:
            return leg
    return leg


def _zoom_window(zoom, time):
    """``zoom`` as the pair ``(t0, t1)`` of floats, s, inside the run's span, or a ParameterError."""
    try:
        t0, t1 = (float(v) for v in zoom)
    except (TypeError, ValueError):
        raise ParameterError(f"zoom = {zoom!r}: must be a pair (t0, t1) of times in s, or None") from None
    lo, hi = float(time[0]), float(time[-1])
    if not (np.isfinite(t0) and np.isfinite(t1) and lo <= t0 < t1 <= hi):
        raise ParameterError(f"zoom = {zoom!r}: must be (t0, t1) with {num(lo)} <= t0 < t1 <= {num(hi)} s "
                             "(the run's time span)")
    return t0, t1


def _zoom_inset(ax, t, u, zoom):
    """An inset in the top half of ``ax`` showing the command ``u`` (mT/m, (n_axes, n_t)) over the window
    ``zoom`` sample by sample, the window marked on the main axes.

    The main axes' view is raised so that the data fill its lower half and the inset covers none of it;
    its y ticks stay those of the data's range.
    """
    t0, t1 = zoom
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, lo + 2.0 * (hi - lo))
    ax.set_yticks([v for v in ax.get_yticks() if lo <= v <= hi])
    inset = ax.inset_axes([0.3, 0.64, 0.45, 0.32])
    sel = (t >= t0) & (t <= t1)
    for i in range(u.shape[0]):
        inset.plot(t[sel], u[i, sel], ".-", lw=0.9, ms=3, color=f"C{i}")
    inset.set_xlim(t0, t1)
    inset.xaxis.set_major_locator(MaxNLocator(4))
    inset.yaxis.set_major_locator(MaxNLocator(3, prune="lower"))    # no y label in the corner of the x ones
    inset.tick_params(labelsize=7)
    inset.grid(True, alpha=0.3)
    ax.indicate_inset_zoom(inset, edgecolor="k", lw=1.0)
    return inset


def literal_text(text: str) -> str:
    """User text (a file name, a label, a value) as matplotlib shows it literally.

    Each ``$`` is escaped, so no pair of them starts mathtext (``a$\\frac$.toml`` would be a mathtext
    error, ``a$b$`` an italic b); the surrogates that stand for a file name's undecodable bytes are shown
    as U+FFFD (matplotlib cannot draw them); other characters that cannot be printed (controls, a
    right-to-left override) as their Python escape, such as ``\\x1b``.

    Parameters
    ----------
    text : str
        The text to show.

    Returns
    -------
    str
        Text for a matplotlib title, label, legend entry or annotation.

    Examples
    --------
    >>> literal_text("a$b$_^.toml")
    'a\\\\$b\\\\$_^.toml'
    """
    shown = "".join("\ufffd" if "\ud800" <= c <= "\udfff" else c if c.isprintable() else repr(c)[1:-1]
                    for c in str(text))
    return shown.replace("$", r"\$")


def _title(fig, title):
    if title:
        fig.suptitle(literal_text(title), fontsize=10)
    return fig


def plot_error_and_gradient(result: SimulationResult | BatchResult, title: str | None = None, member: int = 0,
                            ax: Sequence[Axes] | None = None, zoom: Sequence[float] | None = None) -> Figure:
    """Left: position error e = p_d - p in mm, the wall (R - r, ±0.7 mm for the thesis) dotted. Right: ∇B in mT/m.

    Parameters
    ----------
    result : SimulationResult or BatchResult
        A run of :func:`mrcontrol.simulate`, or a batch of :func:`mrcontrol.simulate_batch`.
    title : str, optional
        Figure title, shown as written (a ``$`` does not start mathtext).
    member : int
        The batch member drawn (ignored for a single run).
    ax : sequence of matplotlib Axes, optional
        The 2 panels to draw into (default: a new figure).
    zoom : (float, float), optional
        ``(t0, t1)``, s: an inset of the gradient panel showing that window sample by sample (a command that
        chatters is a solid block at full scale), the window marked on the main axes.
    """
    tr = trace(result, member)
    zoom = None if zoom is None else _zoom_window(zoom, tr.time)
    one_axis = tr.scenario.n_axes == 1
    fig, (ax_e, ax_u) = panels(ax, 2, (11, 3.6))
    e = tracking_error(tr.p_d, tr.p) * 1e3
    if tr.band is not None:
        ax_e.fill_between(tr.time, tr.band[0] * 1e3, tr.band[1] * 1e3, color="C0", alpha=0.25, lw=0,
                          label="5–95 % over seeds")
    ax_e.plot(tr.time, e, lw=0.9, color="C0",
              label=f"seed {tr.scenario.simulation.seed}" if tr.band is not None else None)
    lim = tr.scenario.wall_room * 1e3
    ax_e.axhline(lim, color="C3", ls=":", lw=0.9, label=f"wall {'±' if one_axis else ''}{num(lim)} mm")
    if one_axis:
        ax_e.axhline(-lim, color="C3", ls=":", lw=0.9)
    finite = e[np.isfinite(e)]
    if finite.size and np.max(np.abs(finite)) < 5 * lim:    # frame the wall target unless far off
        top = max(1.3 * lim, 1.08 * float(np.max(np.abs(finite))))
        ax_e.set_ylim(-top if one_axis else 0, top)
    ax_e.set_xlabel("time (s)")
    ax_e.set_ylabel("position error (mm)" if one_axis else "|position error| (mm)")
    _legend_above(ax_e)
    ax_e.grid(True, alpha=0.3)
    _gradient_axis(ax_u, tr, zoom)
    return _title(fig, title)


def plot_trajectory_and_gradient(result: SimulationResult | BatchResult, title: str | None = None, member: int = 0,
                                 ax: Sequence[Axes] | None = None, zoom: Sequence[float] | None = None) -> Figure:
    """Left: desired (solid) and actual (dotted) position in mm. Right: ∇B in mT/m (Fig. 3-4 style).

    Parameters
    ----------
    result : SimulationResult or BatchResult
        A run of :func:`mrcontrol.simulate`, or a batch of :func:`mrcontrol.simulate_batch`.
    title : str, optional
        Figure title, shown as written (a ``$`` does not start mathtext).
    member : int
        The batch member drawn (ignored for a single run).
    ax : sequence of matplotlib Axes, optional
        The 2 panels to draw into (default: a new figure).
    zoom : (float, float), optional
        ``(t0, t1)``, s: an inset of the gradient panel showing that window sample by sample (a command that
        chatters is a solid block at full scale), the window marked on the main axes.
    """
    tr = trace(result, member)
    zoom = None if zoom is None else _zoom_window(zoom, tr.time)
    fig, (ax_p, ax_u) = panels(ax, 2, (11, 3.6))
    for i, name in enumerate(tr.scenario.axes):
        ax_p.plot(tr.time, tr.p_d[i] * 1e3, "k-", lw=1.0, label=f"desired {name}")
        ax_p.plot(tr.time, tr.p[i] * 1e3, ":", lw=1.6, color=f"C{i}", label=f"actual {name}")
    ax_p.set_xlabel("time (s)")
    ax_p.set_ylabel("position (mm)")
    _legend_above(ax_p)
    ax_p.grid(True, alpha=0.3)
    _gradient_axis(ax_u, tr, zoom)
    return _title(fig, title)


def plot_plane(result: SimulationResult | BatchResult, title: str | None = None, member: int = 0,
               ax: Sequence[Axes] | None = None, zoom: Sequence[float] | None = None) -> Figure:
    """Fig. 3-19 style for a 2-axis run: the path in the plane with the vessel walls and the bead drawn
    at its true radius where the error is largest; the error over time; both axes' field gradients.

    Parameters
    ----------
    result : SimulationResult or BatchResult
        A run of :func:`mrcontrol.simulate`, or a batch of :func:`mrcontrol.simulate_batch`.
    title : str, optional
        Figure title, shown as written (a ``$`` does not start mathtext).
    member : int
        The batch member drawn (ignored for a single run).
    ax : sequence of matplotlib Axes, optional
        The 3 panels to draw into (default: a new figure).
    zoom : (float, float), optional
        ``(t0, t1)``, s: an inset of the gradient panel showing that window sample by sample (a command that
        chatters is a solid block at full scale), the window marked on the main axes.
    """
    tr = trace(result, member)
    zoom = None if zoom is None else _zoom_window(zoom, tr.time)
    sc = tr.scenario
    if sc.n_axes != 2:
        from .errors import ParameterError
        raise ParameterError(f"plot_plane: needs a 2-axis run, got axes {list(sc.axes)}")
    fig, (ax_p, ax_e, ax_u) = panels(ax, 3, (15, 4.2))
    pd_mm, p_mm = tr.p_d * 1e3, tr.p * 1e3
    ax_p.plot(pd_mm[0], pd_mm[1], "k-", lw=1.0, label="desired")
    ax_p.plot(p_mm[0], p_mm[1], ":", lw=1.6, color="C0", label="actual")
    point, unit = sc.geometry
    normal = np.array([-unit[1], unit[0]])
    ends = np.array([np.min(np.tensordot(unit, tr.p_d - point[:, None], 1)),
                     np.max(np.tensordot(unit, tr.p_d - point[:, None], 1))])
    ends = ends + np.array([-2e-3, 2e-3])
    for side in (1, -1):
        wall = (point[:, None] + unit[:, None] * ends[None, :] + side * sc.vessel.radius * normal[:, None]) * 1e3
        ax_p.plot(wall[0], wall[1], "k--", lw=1.0, label="vessel wall" if side == 1 else None)
    e = tracking_error(tr.p_d, tr.p)
    k = int(np.nanargmax(e)) if np.isfinite(e).any() else 0
    ax_p.add_patch(plt.Circle((p_mm[0, k], p_mm[1, k]), sc.bead.radius * 1e3, fill=False, color="C3",
                              label=f"bead at largest error ({e[k] * 1e3:.2f} mm)"))
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.set_xlabel(f"{sc.axes[0]} (mm)")
    ax_p.set_ylabel(f"{sc.axes[1]} (mm)")
    _legend_above(ax_p, fontsize=7)
    ax_p.grid(True, alpha=0.3)
    if tr.band is not None:
        ax_e.fill_between(tr.time, tr.band[0] * 1e3, tr.band[1] * 1e3, color="C0", alpha=0.25, lw=0,
                          label="5–95 % over seeds")
    ax_e.plot(tr.time, e * 1e3, lw=0.9, color="C0")
    room = (sc.vessel.radius - sc.bead.radius) * 1e3
    ax_e.axhline(room, color="C3", ls=":", lw=0.9, label=f"R - r = {room:.2g} mm")
    ax_e.set_xlabel("time (s)")
    ax_e.set_ylabel("|position error| (mm)")
    _legend_above(ax_e)
    ax_e.grid(True, alpha=0.3)
    _gradient_axis(ax_u, tr, zoom)
    return _title(fig, title)


def plot_run(result: SimulationResult | BatchResult, title: str | None = None, kind: str = "error", member: int = 0,
             ax: Sequence[Axes] | None = None, zoom: Sequence[float] | None = None) -> Figure:
    """``kind="error"`` → :func:`plot_error_and_gradient`; ``"trajectory"`` → the Fig. 3-4 style;
    ``"plane"`` → :func:`plot_plane`.

    Parameters
    ----------
    result : SimulationResult or BatchResult
        A run of :func:`mrcontrol.simulate`, or a batch of :func:`mrcontrol.simulate_batch`.
    title : str, optional
        Figure title, shown as written (a ``$`` does not start mathtext).
    kind : {"error", "trajectory", "plane"}
        Which figure.
    member : int
        The batch member drawn (ignored for a single run).
    ax : sequence of matplotlib Axes, optional
        The panels to draw into: 2, or 3 for ``"plane"`` (default: a new figure).
    zoom : (float, float), optional
        ``(t0, t1)``, s: an inset of the gradient panel showing that window sample by sample (a command that
        chatters is a solid block at full scale), the window marked on the main axes.
    """
    kinds = {"error": plot_error_and_gradient, "trajectory": plot_trajectory_and_gradient, "plane": plot_plane}
    if kind not in kinds:
        raise ParameterError(f"kind = {kind!r}: must be one of {', '.join(map(repr, kinds))}")
    return kinds[kind](result, title, member, ax, zoom)


def save_figure(fig: Figure, path: str | os.PathLike[str], dpi: int = 120) -> str | os.PathLike[str]:
    """Save ``fig`` as PNG at ``path`` atomically (a temporary file, then a rename) and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or path-like
    dpi : int
        Resolution, dots per inch.
    """
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path


def png_bytes(fig: Figure, dpi: int = 120) -> bytes:
    """``fig`` as PNG bytes, and closed: a report renders its picture before it writes any of its files.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    dpi : int
        Resolution, dots per inch.

    Returns
    -------
    bytes
    """
    try:
        buf = io.BytesIO()
        fig.savefig(buf, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return buf.getvalue()


def show_or_save(fig: Figure, path: str | os.PathLike[str], dpi: int = 120) -> str | os.PathLike[str]:
    """Save ``fig`` as PNG at ``path`` (atomically), say so, and show it when the backend is interactive.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or path-like
    dpi : int
        Resolution, dots per inch.
    """
    import matplotlib
    interactive = matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo", "template")
    if interactive:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
        print(f"wrote {path}")
        plt.show()
    else:
        save_figure(fig, path, dpi)
        print(f"wrote {path}")
    return path


#: Ticks per decade that :func:`plain_log_axis` tries, densest first.
_LOG_SUBS = (tuple(range(1, 10)), (1.0, 2.0, 3.0, 5.0), (1.0, 2.0, 5.0), (1.0,))


def plain_log_axis(axis: Axis) -> None:
    """A log ``axis`` with ticks as plain numbers (2, 5, 10, 20; 0.3, 0.4, …), never ``6×10⁰``.

    Call it once the view limits are final. The ticks per decade are the densest of 1–9, 1-2-3-5, 1-2-5
    and 1 whose labels keep a label's width (height, on a y axis) apart at the axis's present length; a
    span too narrow for two of them gets evenly spaced ticks. Minor ticks are unlabelled.

    Parameters
    ----------
    axis : matplotlib.axis.Axis
        ``ax.xaxis`` or ``ax.yaxis`` of an Axes on a log scale.
    """
    from matplotlib.font_manager import FontProperties
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    if not 0 < lo < hi:
        return
    ax: Any = axis.axes
    label = (lambda v: f"{v:.4g}")
    horizontal = axis is ax.xaxis
    size = FontProperties(
        size=plt.rcParams["xtick.labelsize" if horizontal else "ytick.labelsize"]).get_size_in_points()
    w, h = ax.figure.get_size_inches()
    length = 72.0 * (ax.get_position().width * w if horizontal else ax.get_position().height * h)   # points
    per_decade = length / math.log10(hi / lo)
    ticks = []
    for subs in _LOG_SUBS:
        ticks = [t for t in LogLocator(base=10, subs=subs, numticks=99).tick_values(lo, hi) if lo <= t <= hi]
        if len(ticks) < 2:
            continue
        need = (1.0 + 0.62 * max(len(label(t)) for t in ticks)) * size if horizontal else 1.8 * size
        if min(np.diff(np.log10(ticks))) * per_decade >= need:
            break
    if len(ticks) < 2:                            # narrower than two of the 1-9 ticks: evenly spaced ones
        ticks = [t for t in MaxNLocator(nbins=4).tick_values(lo, hi) if lo <= t <= hi and t > 0]
    axis.set_major_locator(FixedLocator(ticks))
    axis.set_major_formatter(FuncFormatter(lambda v, _: label(v)))
    axis.set_minor_locator(LogLocator(base=10, subs=tuple(range(2, 10)), numticks=99))
    axis.set_minor_formatter(NullFormatter())


def wrapped_title(first: str, *rest: str, width: int = 110) -> str:
    """A title (or legend entry) of ``first`` and the lines ``rest`` (user text, shown literally), each
    wrapped to ``width`` characters so that none is clipped.

    Parameters
    ----------
    first : str
        The first line.
    *rest : str
        Further lines.
    width : int
        Characters per line at most.

    Returns
    -------
    str

    Examples
    --------
    >>> print(wrapped_title("a b c", "in $", width=3))
    a b
    c
    in
    \\$
    """
    import textwrap

    return "\n".join(literal_text(w) for line in (first, *rest) for w in textwrap.wrap(line, width))

