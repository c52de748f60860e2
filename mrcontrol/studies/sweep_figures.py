"""The pictures of a sweep: :func:`lineplot` for one grid key, :func:`heatmap` for two and
:func:`heatmap_grid` for three or more, drawn from a :class:`~mrcontrol.studies.sweep.SweepTable`.

The line plot gives the median over seeds against the key, with the seeds' band and the metric's limit
(the wall R − r for the error peaks); a heat map gives the median per cell, cells where a seed diverged
grey and marked D, where one touched the wall marked W, and the scenario's own point starred. Every
legend lies off the data, below the axes.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _validate as _v
from .._format import num
from ..errors import ParameterError
from ..metrics import METRIC_KEYS, METRIC_LABELS, metric_name
from ..scenario import Scenario
from ._stats import percentiles
from .sweep_table import SweepTable, check_scenario, current_value, hashable, swept_keys

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["heatmap", "heatmap_grid", "lineplot"]

#: Units of the scenario keys most often swept, for the axis labels (SI, as the scenario file).
_KEY_UNITS = {"controller.Gbar": "(T/m)/(m/s²)", "controller.Kd": "1/s", "controller.Kp": "1/s²",
              "bead.radius": "m", "bead.density": "kg/m³", "bead.magnetization": "A/m", "blood.viscosity": "Pa s",
              "blood.density": "kg/m³", "blood.flow.mean": "m/s", "blood.flow.amplitude": "m/s",
              "blood.flow.frequency": "Hz", "actuator.u_max": "T/m", "sensor.amplitude": "m",
              "filter.time_constant": "s", "simulation.duration": "s", "simulation.sample_time": "s",
              "disturbance.force": "N", "disturbance.start": "s", "vessel.radius": "m"}
#: Panels drawn of a sweep over three keys or more, by default (the first ones, in the grid's order).
PANELS = 12
#: The most panels ``heatmap_grid`` draws when asked (a figure of more would be unreadable).
_MOST_PANELS = 100
#: Below this many seeds per grid point the line plot's band is the seeds' range (min to max); from it
#: on, their 5-95 % (the percentiles of a few seeds would only interpolate between them).
_BAND_SEEDS = 10
#: The metrics with a limit a reader compares them to: the wall (R - r, mm), the wall contact (0 mm), the
#: actuator's limit (T/m).
_WALL_METRICS = ("peak_abs_error_mm", "transient_peak_mm", "error_max_mm", "hold_max_mm")


def heatmap(table: SweepTable, x: str, y: str, metric: str = "peak_abs_error_mm", mark: tuple[Any, Any] | None = None,
            title: str | None = None, ax: Axes | None = None, mark_label: str | None = None) -> Figure:
    """A heat map of the median of ``metric`` over seeds on the grid ``x`` × ``y``.

    Cells where any seed diverged are grey and marked ``D``; cells where a seed touched the wall (but
    none diverged) are marked ``W``; the legend, below the map, explains both. A key whose values are
    numbers is a numeric axis; any other (a string such as ``sensor.noise``, a per-axis list) is
    categorical, one labelled column or row per value in the grid's order. ``mark`` = (x value, y value)
    draws a star; a point off the grid is named in the legend instead. A cell whose median is infinite
    is grey and labelled inf.

    Parameters
    ----------
    table : SweepTable
        A sweep over (at least) the keys ``x`` and ``y``.
    x, y : str
        Two different swept keys, on the axes.
    metric : str
        The metric coloured (its median over seeds), one of :data:`~mrcontrol.metrics.METRIC_KEYS`.
    mark : tuple, optional
        ``(x value, y value)`` marked with a star: the scenario's own values (the CLI passes them).
    title : str, optional
        The title (default names the metric and the seeds per cell).
    ax : matplotlib Axes, optional
        The Axes to draw into (default: a new figure).
    mark_label : str, optional
        The legend's name of the mark. Default: "the thesis's Gbar and Ktsm" when the mark is the thesis's
        default values of ``x`` and ``y``, else "your scenario's Gbar and Ktsm" (each key named).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ParameterError
        For a table that is not a SweepTable, a key not swept in it, ``x == y``, an unknown metric, or a
        ``mark`` that is not a pair.
    """
    from ..plotting import literal_text, panels
    _check_heatmap(table, x, y, metric, mark)
    own = ax is None
    fig, (ax,) = panels(ax, 1, (8, 6.5))
    cells = _cells(table, x, y, metric)
    label = _mark_label((x, y), mark) if mark_label is None else literal_text(mark_label)
    im, handles = _draw_map(ax, cells, (x, y), metric, _norm(_shown_cells(cells)), mark, label)
    _colorbar(fig, im, ax, metric)
    ax.set(xlabel=_label(x), ylabel=_label(y), title=literal_text(title) if title else _map_title(metric, cells))
    _legend_below(fig, ax, handles, own)
    return fig


def _colorbar(fig, im, ax, metric):
    """The colour bar, labelled with the metric and its unit; a log scale's ticks as plain numbers."""
    from matplotlib.colors import LogNorm

    from ..plotting import plain_log_axis
    bar = fig.colorbar(im, ax=ax, label=f"median {METRIC_LABELS[metric]}")
    if isinstance(im.norm, LogNorm):
        plain_log_axis(bar.ax.yaxis)
    return bar


def _map_title(metric, cells):
    n = cells[5]
    return f"{metric_name(metric)}, median over {n} seed{'s' if n != 1 else ''} per cell"


def _shown_cells(cells):
    Z, div = cells[2], cells[3]
    return np.where(div, np.nan, Z)


def _draw_map(ax, cells, keys, metric, norm, mark, label, max_ticks=12):
    """Draw the cells of :func:`_cells` into ``ax``; returns the mesh and the legend's handles."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from ..plotting import literal_text
    xs, ys, Z, div, wall, _ = cells
    (xe, xpos, xticks), (ye, ypos, yticks) = _axis(xs), _axis(ys)
    shown = _shown_cells(cells)
    cmap = plt.get_cmap("viridis").with_extremes(over="C3", under="C0", bad="0.85")
    im = ax.pcolormesh(xe, ye, shown, shading="flat", cmap=cmap, norm=norm)
    for i, vy in enumerate(ypos):
        for j, vx in enumerate(xpos):
            if div[i, j]:
                ax.text(vx, vy, "D", ha="center", va="center", fontsize=9, color="C3")
            elif np.isinf(Z[i, j]):
                ax.text(vx, vy, num(Z[i, j]), ha="center", va="center", fontsize=7, color="k")
            elif wall[i, j]:
                ax.text(vx, vy, "W", ha="center", va="center", fontsize=9, color=_text_colour(im, Z[i, j]))
    for axis, pos, ticks in ((ax.xaxis, xpos, xticks), (ax.yaxis, ypos, yticks)):
        if ticks is not None:
            axis.set_ticks(range(len(ticks)), [literal_text(t) for t in ticks])
        elif len(pos) <= max_ticks:                  # a few values: a tick at each
            axis.set_ticks(pos, [num(v) for v in pos])
    if xticks is not None and max(len(t) for t in xticks) * len(xticks) > 60 * max_ticks / 12:
        ax.tick_params(axis="x", labelrotation=30)
    handles = []
    if mark is not None:
        star = _mark(ax, mark, (xs, ys), (xticks, yticks), keys, label)
        handles.append((star, star.get_label()))
    if wall.any():
        handles.append((Line2D([], [], ls="", marker=r"$\mathrm{W}$", ms=8, color="k"),
                        "a seed touched the wall"))
    if div.any():
        grey = Line2D([], [], ls="", marker="s", ms=12, mfc="0.85", mec="0.6")
        handles.append(((grey, Line2D([], [], ls="", marker=r"$\mathrm{D}$", ms=7, color="C3")),
                        "a seed diverged (grey)"))
    return im, handles


def _legend_below(fig, ax, pairs, own):
    """The legend of ``(handle, label)`` pairs under the plot, off the data: the figure's (a new figure)
    or under ``ax`` (the user's)."""
    if not pairs:
        return
    handles, labels = [h for h, _ in pairs], [lab for _, lab in pairs]
    ncol = min(len(handles), 3)
    if own:
        _figure_legend(fig, handles, labels)
    else:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=ncol, fontsize=8,
                  frameon=False)


def _figure_legend(fig, handles, labels):
    """The figure's legend below its axes, in as many columns (up to 3) as fit its width."""
    renderer = fig.canvas.get_renderer()
    for ncol in range(min(len(handles), 3), 0, -1):
        legend = fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=9, frameon=False)
        if ncol == 1 or legend.get_window_extent(renderer).width <= 0.98 * fig.bbox.width:
            return legend
        legend.remove()


def _mark_label(keys, mark):
    """What the mark is: the thesis's values of ``keys`` when it is the thesis's defaults, else the
    user's scenario's (each key named: ``Gbar`` for a gain, the dotted key otherwise)."""
    from ..plotting import literal_text
    if mark is None:
        return ""
    thesis = Scenario()
    own = all(hashable(current_value(k, thesis)) == hashable(v) for k, v in zip(keys, mark))
    names = [k.split(".", 1)[1] if k.startswith("controller.") else k for k in keys]
    names = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return literal_text(f"the thesis's {names}" if own else f"your scenario's {names}")


def _check_heatmap(table, x, y, metric, mark, size=2):
    _check_table(table, metric, (("x", x), ("y", y)), "heatmap")
    if x == y:
        raise ParameterError(f"heatmap x = y = {x!r}: give two different swept keys")
    if size == 2 and mark is not None and (isinstance(mark, (str, bytes)) or not hasattr(mark, "__len__")
                                          or len(mark) != 2):
        raise ParameterError(f"heatmap mark = {mark!r}: must be a pair (x value, y value)")


def _check_table(table, metric, named_keys, where):
    if not isinstance(table, SweepTable):
        raise ParameterError(f"table = {table!r}: must be a SweepTable (what mrcontrol.sweep returns)")
    keys = swept_keys(table)
    for name, key in named_keys:
        if key not in keys:
            raise ParameterError(f"{where} {name} = {key!r}: not a swept key of the table; its keys are "
                                 f"{', '.join(keys) or '(none)'}")
    if metric not in METRIC_KEYS or metric not in table.columns:
        raise ParameterError(f"{where} metric = {metric!r}: must be one of {', '.join(METRIC_KEYS)}")
    if not len(table):
        raise ParameterError(f"{where}: the table has no rows")


def _numeric(values):
    return all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
               and math.isfinite(v) for v in values)


def _axis(values):
    """Cell edges, cell centres and tick labels (None: the values themselves) of one heat-map axis: at
    the values for evenly spaced numbers, else one equal cell per value (a string, a per-axis list, or
    numbers unevenly spaced, whose narrow cells would vanish beside a wide one)."""
    if _numeric(values):
        v = np.asarray(values, dtype=float)
        if v.size < 3 or np.allclose(np.diff(v), v[1] - v[0], rtol=1e-6, atol=0):
            return _edges(values), v.tolist(), None
    n = len(values)
    return np.arange(n + 1) - 0.5, list(range(n)), [v if isinstance(v, str) else num(v) for v in values]


def _text_colour(im, value):
    # black on the bright end of the colour map, white on the dark end
    r, g, b, _ = im.cmap(im.norm(value)) if np.isfinite(value) else (0.85, 0.85, 0.85, 1)
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "w"


def _norm(shown):
    # The colour scale of the finite cells (an infinite one is drawn grey and labelled inf), on a
    # log scale when they are all positive and span more than 20x: it keeps the good cells apart.
    from matplotlib.colors import LogNorm, Normalize
    finite = shown[np.isfinite(shown)]
    if not finite.size:
        return None
    lo, hi = float(finite.min()), float(finite.max())
    return LogNorm(lo, hi) if lo > 0 and hi / lo > 20 else Normalize(lo, hi)


def _label(key):
    unit = _KEY_UNITS.get(key)
    if not unit:
        return key
    return f"{key} [{unit}]" if "(" in unit else f"{key} ({unit})"


def _mark(ax, mark, values, ticks, keys, label):
    """The star at ``mark``: at its value on a numeric axis, at its category on a categorical one.
    Returns its legend handle (a point off the grid: a handle naming it)."""
    at = [_position(v, vals, tick) for v, vals, tick in zip(mark, values, ticks)]
    if None in at:
        return ax.plot([], [], marker="*", ls="", ms=12, color="C1", mec="k",
                       label=f"{label}, not on the grid:\n{_where(keys, mark)}")[0]
    return ax.plot([at[0]], [at[1]], marker="*", ls="", ms=16, color="C1", mec="k", label=label)[0]


def _position(v, vals, tick):
    """Where ``v`` is on an axis of ``vals`` (numeric within its cells' edges, or a category), or None."""
    if tick is None:
        edges = _edges(vals)
        return float(v) if _numeric([v]) and edges[0] <= v <= edges[-1] else None
    frozen = [hashable(c) for c in vals]
    return frozen.index(hashable(v)) if hashable(v) in frozen else None


def _where(keys, values):
    from ..plotting import literal_text
    return ", ".join(f"{k} = {literal_text(v) if isinstance(v, str) else num(v)}" for k, v in zip(keys, values))


def _values(table, key):
    """The grid values of ``key``: sorted numbers, or categories in the grid's order."""
    seen = {}
    for r in table:
        seen.setdefault(hashable(r[key]), r[key])
    vals = list(seen.values())
    return sorted(vals) if _numeric(vals) else vals


def _cells(table, x, y, metric):
    """The grid values of ``x`` and ``y`` and, per cell, the median of ``metric`` and whether any seed
    diverged or touched the wall; last, the most seeds of a cell."""
    xs, ys = _values(table, x), _values(table, y)
    xi = {hashable(v): j for j, v in enumerate(xs)}
    yi = {hashable(v): i for i, v in enumerate(ys)}
    Z = np.full((len(ys), len(xs)), np.nan)
    div = np.zeros_like(Z, bool)
    wall = np.zeros_like(Z, bool)
    cells = {}
    for r in table:
        cells.setdefault((yi[hashable(r[y])], xi[hashable(r[x])]), []).append(r)
    for (i, j), rows in cells.items():
        Z[i, j] = _median([r[metric] for r in rows])
        div[i, j] = any(r["diverged"] for r in rows)
        wall[i, j] = any(r["wall_contact"] for r in rows)
    return xs, ys, Z, div, wall, max(len(rows) for rows in cells.values())


def _median(values):
    vals = np.array(values, dtype=float)
    known = vals[~np.isnan(vals)]       # percentiles' median is of finite values; an infinite stays
    return percentiles(vals, (50,), empty=float(np.median(known)) if known.size else math.nan)[0]


def _edges(v):
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        half = 0.5 if v[0] == 0 else 0.05 * abs(v[0])
        return np.array([v[0] - half, v[0] + half])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def heatmap_grid(table: SweepTable, x: str, y: str, metric: str = "peak_abs_error_mm",
                 mark: Any = None, max_panels: int = PANELS, title: str | None = None,
                 mark_label: str | None = None) -> Figure:
    """Small multiples of a sweep over three keys or more: a heat map over ``x`` × ``y`` per value of the others.

    One panel per combination of the other swept keys' values (in the grid's order, at most
    ``max_panels``; the title says when some are left out), on one colour scale and one colour bar, the
    cells marked as in :func:`heatmap`.

    Parameters
    ----------
    table : SweepTable
        A sweep over ``x``, ``y`` and at least one more key.
    x, y : str
        Two different swept keys, on each panel's axes.
    metric : str
        The metric coloured (its median over seeds), one of :data:`~mrcontrol.metrics.METRIC_KEYS`.
    mark : dict, optional
        Swept key → value of a point (the scenario's own), starred in the panel of its other values.
    max_panels : int
        The most panels drawn, 1 to 100.
    title : str, optional
        The figure's title (default names the metric, the seeds and the panels' keys).
    mark_label : str, optional
        The legend's name of the mark (default as :func:`heatmap`'s, naming every swept key).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ParameterError
        For a table that is not a SweepTable, a key not swept in it, ``x == y``, a table of fewer than
        three keys, an unknown metric, a ``mark`` that is not a dict of every swept key, or
        ``max_panels`` not an integer from 1 to 100.
    """
    import matplotlib.pyplot as plt

    from ..plotting import literal_text
    _check_heatmap(table, x, y, metric, mark, size=None)
    keys = swept_keys(table)
    others = [k for k in keys if k not in (x, y)]
    _check_grid_args(keys, others, mark, max_panels)
    combos, cells, total = _panels(table, x, y, others, metric, max_panels)
    norm = _norm(np.concatenate([_shown_cells(c).ravel() for c in cells]))
    ncols = len(combos) if len(combos) <= 3 else math.ceil(math.sqrt(len(combos)))
    nrows = math.ceil(len(combos) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.4 * ncols + 1.6, 2.9 * nrows + 1.6), sharex=True,
                             sharey=True, constrained_layout=True, squeeze=False)
    label = _mark_label(keys, [mark[k] for k in keys]) if mark is not None and mark_label is None \
        else literal_text(mark_label or "")
    handles: dict[str, Any]
    handles, starred, im = {}, False, None
    for ax, combo, c in zip(axes.flat, combos, cells):
        here = mark is not None and all(hashable(mark[k]) == hashable(v) for k, v in zip(others, combo))
        im, hs = _draw_map(ax, c, (x, y), metric, norm, (mark[x], mark[y]) if here else None, label, max_ticks=6)
        starred |= here
        for h, lab in hs:
            handles.setdefault(lab, (h, lab))
        ax.set_title(_where(others, combo), fontsize=9)
        ax.set(xlabel=_label(x), ylabel=_label(y))
        ax.label_outer()
    for ax in axes.flat[len(combos):]:
        ax.set_visible(False)
    if mark is not None and not starred:
        h = axes.flat[0].plot([], [], marker="*", ls="", ms=12, color="C1", mec="k",
                              label=f"{label}, not in a panel shown:\n{_where(others, [mark[k] for k in others])}")[0]
        handles = {h.get_label(): (h, h.get_label()), **handles}
    _colorbar(fig, im, axes, metric)
    fig.suptitle(literal_text(title) if title else _grid_title(metric, cells, others, len(combos), total), fontsize=11)
    _legend_below(fig, axes.flat[0], sorted(handles.values(), key=lambda p: not p[1].startswith(label)), True)
    return fig


def _panels(table, x, y, others, metric, max_panels):
    """The first ``max_panels`` combinations of the ``others``' values (in the grid's order), each
    panel's :func:`_cells`, and the number of combinations in the table."""
    subsets = {}
    for r in table:
        subsets.setdefault(tuple(hashable(r[k]) for k in others), []).append(r)
    combos = [c for c in itertools.product(*(_values(table, k) for k in others))
              if tuple(hashable(v) for v in c) in subsets][:max_panels]
    cells = [_cells(SweepTable(subsets[tuple(hashable(v) for v in c)], table.columns), x, y, metric) for c in combos]
    return combos, cells, len(subsets)


def _check_grid_args(keys, others, mark, max_panels):
    if not others:
        raise ParameterError(f"heatmap_grid: the table sweeps {len(keys)} key(s) ({', '.join(keys)}); small "
                             "multiples need three or more (two keys: heatmap, one: lineplot)")
    _v.integer("heatmap_grid max_panels", max_panels, ge=1, le=_MOST_PANELS)
    if mark is not None and (not isinstance(mark, Mapping) or set(mark) != set(keys)):
        raise ParameterError(f"heatmap_grid mark = {mark!r}: must be a dict of every swept key "
                             f"({', '.join(keys)}) to its value")


def _grid_title(metric, cells, others, shown, total):
    n = max(c[5] for c in cells)
    head = (f"{metric_name(metric)}, median over {n} seed{'s' if n != 1 else ''} per cell; "
            f"one panel per {', '.join(others)}")
    return head + (f"\n(the first {shown} of {total} panels)" if shown < total else "")


def lineplot(table: SweepTable, x: str, metric: str = "peak_abs_error_mm", mark: Any = None,
             scenario: Scenario | None = None, title: str | None = None, ax: Axes | None = None,
             mark_label: str | None = None) -> Figure:
    """The median of ``metric`` over seeds against the one swept key ``x``, with the seeds' band.

    The band is the seeds' range (min to max) with fewer than 10 seeds per point, else their 5-95 %;
    the legend says which. The metric's limit, where it has one, is drawn dotted: the wall ``R - r`` for
    the error peaks, 0 for the wall clearance, ``actuator.u_max`` for ``max_abs_u`` (from ``scenario``,
    or per point when ``x`` changes it). Points where a seed diverged are marked ``D``, where a seed
    touched the wall ``W``. Numbers spanning more than 20x and unevenly spaced get a log axis; any
    other value (a string, a per-axis list) is a category.

    Parameters
    ----------
    table : SweepTable
        A sweep over ``x``.
    x : str
        The swept key on the horizontal axis.
    metric : str
        The metric, one of :data:`~mrcontrol.metrics.METRIC_KEYS`.
    mark : optional
        The scenario's own value of ``x``, drawn as a dashed vertical line (off the grid: named in the legend).
    scenario : Scenario, optional
        The sweep's base scenario, for the limit (default the thesis's).
    title : str, optional
        The title (default names the metric and the band).
    ax : matplotlib Axes, optional
        The Axes to draw into (default: a new figure).
    mark_label : str, optional
        The legend's name of the mark (default as :func:`heatmap`'s).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ParameterError
        For a table that is not a SweepTable, a key not swept in it, a table sweeping another key too,
        an unknown metric or a scenario that is not a Scenario.
    """
    from ..plotting import literal_text, panels
    _check_table(table, metric, (("x", x),), "lineplot")
    if len(swept_keys(table)) > 1:
        raise ParameterError(f"lineplot: the table sweeps {', '.join(swept_keys(table))}; a line plot is of a sweep "
                             f"over x = {x!r} alone, its seeds the band (two keys: heatmap, more: heatmap_grid)")
    scenario = Scenario() if scenario is None else scenario
    check_scenario(scenario)
    own = ax is None
    fig, (ax,) = panels(ax, 1, (7, 4.8))
    xs = _values(table, x)
    pos, ticks = _line_positions(xs)
    stats = _point_stats(table, x, xs, metric)
    n = max(s[4] for s in stats)
    band = "min–max" if n < _BAND_SEEDS else "5–95 %"
    med, lo, hi = (np.array([s[i] for s in stats]) for i in range(3))
    ax.fill_between(pos, lo, hi, color="C0", alpha=0.25, lw=0, label=f"{band} over {n} seed{'s' if n != 1 else ''}")
    ax.plot(pos, med, "o-", color="C0", ms=4, lw=1.5, label="median")
    _flag_points(ax, pos, med, stats)
    _limit_line(ax, metric, x, xs, pos, scenario)
    if mark is not None:
        _mark_line(ax, x, mark, xs, pos, ticks,
                   _mark_label((x,), (mark,)) if mark_label is None else literal_text(mark_label))
    _line_axes(ax, pos, ticks, med, lo, hi)
    if not np.isfinite(med).any():        # nothing finite to autoscale on: the grid's span
        ax.set_xlim(*((pos[0] - 0.5, pos[-1] + 0.5) if ticks is not None else _edges(pos)[[0, -1]]))
    ax.margins(y=0.12)                    # room above the top point for its letter
    ax.set(xlabel=_label(x), ylabel=METRIC_LABELS[metric],
           title=literal_text(title) if title else f"{metric_name(metric)}: median and {band} over seeds")
    ax.grid(True, alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if own:
        _figure_legend(fig, handles, labels)
    else:
        ax.legend(loc="best", fontsize=8)
    return fig


def _line_positions(xs):
    """Positions on the horizontal axis and tick labels (None: numeric) of the line plot's values."""
    if _numeric(xs):
        return np.asarray(xs, dtype=float), None
    return np.arange(len(xs), dtype=float), [v if isinstance(v, str) else num(v) for v in xs]


def _point_stats(table, x, xs, metric):
    """Per value of ``x``: median, band low, band high, (any diverged, any wall contact), seeds."""
    groups = {}
    for r in table:
        groups.setdefault(hashable(r[x]), []).append(r)
    n = max(len(rows) for rows in groups.values())
    qs = (0, 100) if n < _BAND_SEEDS else (5, 95)
    out = []
    for v in xs:
        rows = groups[hashable(v)]
        vals = np.array([r[metric] for r in rows], dtype=float)
        finite = vals[np.isfinite(vals)]
        lo, hi = percentiles(finite, qs) if finite.size else (math.nan, math.nan)
        flags = (any(r["diverged"] for r in rows), any(r["wall_contact"] for r in rows))
        out.append((_median(vals), lo, hi, flags, len(rows)))
    return out


def _flag_points(ax, pos, med, stats):
    """``D`` over the points where a seed diverged, ``W`` where one touched the wall (none diverged)."""
    for letter, colour, pick, label in (("D", "C3", lambda f: f[0], "a seed diverged"),
                                        ("W", "k", lambda f: f[1] and not f[0], "a seed touched the wall")):
        idx = [i for i, s in enumerate(stats) if pick(s[3]) and np.isfinite(med[i])]
        off = [i for i, s in enumerate(stats) if pick(s[3]) and not np.isfinite(med[i])]
        if idx or off:                    # the letters over finite medians, and the legend's entry
            ax.plot(pos[idx], med[idx], ls="", marker=rf"$\mathrm{{{letter}}}$", ms=9, color=colour,
                    label=label, transform=_above(ax))
        for i in off:                     # no finite median to stand on: at the top of the axes
            ax.text(pos[i], 0.97, letter, transform=ax.get_xaxis_transform(), ha="center", va="top", color=colour)


def _above(ax):
    # the letters stand 11 points above their points, clear of the median's marker
    from matplotlib.transforms import ScaledTranslation
    return ax.transData + ScaledTranslation(0, 11 / 72, ax.figure.dpi_scale_trans)


def _limit_line(ax, metric, x, xs, pos, scenario):
    """The metric's limit as a dotted red line: constant (a guide across the axes) or per point."""
    def limit(sc):
        if metric in _WALL_METRICS:
            return sc.wall_room * 1e3
        if metric == "min_wall_clearance_mm":
            return 0.0
        if metric == "max_abs_u" and sc.actuator.u_max is not None:
            return sc.actuator.u_max
        return None
    if metric not in _WALL_METRICS + ("min_wall_clearance_mm", "max_abs_u"):
        return
    if x in ("vessel.radius", "bead.radius", "actuator.u_max") and metric != "min_wall_clearance_mm":
        values = [limit(scenario.updated({x: v})) for v in xs]       # the limit moves with the key
        if None not in values:
            ax.plot(pos, values, color="C3", ls=":", lw=1.2, label=_limit_label(metric, None))
    elif limit(scenario) is not None:
        ax.axhline(limit(scenario), color="C3", ls=":", lw=1.2, label=_limit_label(metric, limit(scenario)))


def _limit_label(metric, value):
    at = "" if value is None else f" = {num(value)}"
    if metric in _WALL_METRICS:
        return f"wall, R − r{at} mm" if value is not None else "wall, R − r (mm)"
    if metric == "min_wall_clearance_mm":
        return "wall contact, clearance 0 mm"
    return f"actuator limit u_max{at} T/m" if value is not None else "actuator limit u_max (T/m)"


def _mark_line(ax, x, mark, xs, pos, ticks, label):
    """The scenario's own value of ``x``: a dashed vertical line, or a legend entry naming it off the grid."""
    if ticks is None:
        inside = _numeric([mark]) and pos.min() <= mark <= pos.max()
        at = float(mark) if inside else None
    else:
        at = _position(mark, xs, ticks)
    if at is None:
        ax.plot([], [], ls="--", color="C1", label=f"{label}, not on the grid:\n{_where((x,), (mark,))}")
    else:
        ax.axvline(at, ls="--", lw=1.2, color="C1", label=f"{label} = {_where((x,), (mark,)).split(' = ', 1)[1]}")


def _line_axes(ax, pos, ticks, med, lo, hi):
    """Ticks at categories; log scales for positive numbers spanning more than 20x (x unevenly spaced)."""
    from ..plotting import literal_text, plain_log_axis
    if ticks is not None:
        ax.set_xticks(pos, [literal_text(t) for t in ticks])
        if max(len(t) for t in ticks) * len(ticks) > 50:
            ax.tick_params(axis="x", labelrotation=30)
    elif len(pos) >= 3 and pos.min() > 0 and pos.max() / pos.min() > 20 \
            and not np.allclose(np.diff(pos), pos[1] - pos[0], rtol=1e-6, atol=0):
        ax.set_xscale("log")
        plain_log_axis(ax.xaxis)
    y = np.concatenate([med, lo, hi])
    y = y[np.isfinite(y)]
    if y.size and y.min() > 0 and y.max() / y.min() > 20:
        ax.set_yscale("log")
        plain_log_axis(ax.yaxis)


#: The picture of a sweep over 1, 2, or 3 or more keys: its file name.
