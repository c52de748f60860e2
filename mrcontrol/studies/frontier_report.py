"""The presentation of a :func:`~mrcontrol.studies.frontier.frontier` result: its table, CSV, figure and files.

:func:`frontier_markdown` (``frontier.md``: held-out numbers only), :func:`frontier_csv` (one row per judged
point), :func:`plot_frontier` (the held-out p95 peak and wall contact against the median TV),
:func:`pareto_lines` (the command line's lines of the Pareto-optimal points) and :func:`write_frontier`
(all four files, each written whole or not at all). The study itself, tuning and judging, lives in
:mod:`mrcontrol.studies.frontier`, which re-exports these names.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _io
from .._format import markdown_table, num, percent
from ..errors import ParameterError
from ..metrics import WALL_LIMIT
from ..placements import PLACEMENTS
from ._seeds import seed_span

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["WALL_MM", "frontier_markdown", "frontier_csv", "plot_frontier", "pareto_lines", "write_frontier"]

#: The wall (mm): a peak |e| at or above it touches the vessel wall.
WALL_MM = WALL_LIMIT * 1e3


_COLUMNS = ("label", "kind", "placement", "cap_mm", "p95_peak_mm", "wall_contact_fraction", "median_tv", "tv_cut",
            "pareto", "pareto_in_placement", "diverged_fraction", "median_peak_mm", "tuning_p95_peak_mm",
            "tuning_median_tv", "tuning_feasible", "source", "settings")


def _flat(r):
    t = r["tuning"] or {}
    return {**{k: r[k] for k in _COLUMNS[:12]}, "tuning_p95_peak_mm": t.get("p95_peak_mm"),
            "tuning_median_tv": t.get("median_tv"), "tuning_feasible": t.get("feasible"), "source": r["source"],
            "settings": "; ".join(f"{k}={v}" for k, v in r["settings"].items())}


def frontier_csv(r: Mapping[str, Any]) -> str:
    """CSV text of a :func:`~mrcontrol.studies.frontier.frontier` result: one row per judged point (mm, T/m, fractions).

    Parameters
    ----------
    r : dict
        A result of :func:`~mrcontrol.studies.frontier.frontier`.

    Returns
    -------
    str
    """
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in r["points"]:
        w.writerow({k: ("" if v is None else repr(v) if isinstance(v, float) else v) for k, v in _flat(row).items()})
    return buf.getvalue()


def frontier_markdown(r: Mapping[str, Any]) -> str:
    """The ``frontier.md`` text of a :func:`~mrcontrol.studies.frontier.frontier` result: held-out numbers only.

    Parameters
    ----------
    r : dict
        A result of :func:`~mrcontrol.studies.frontier.frontier`.

    Returns
    -------
    str
    """
    b, held, tun = r["baseline"], r["held_out_seeds"], r["tuning_seeds"]
    lines = [
        "# Pareto frontier of the filter placements under noise", "",
        f"Scenario {r['scenario_label']}. Tuned on {len(tun)} seeds ({seed_span(tun)}), {r['budget']} candidate sets "
        f"per placement and cap ({r['evaluations']} in all); **every number below is on {len(held)} held-out "
        f"seeds ({seed_span(held)}) the search never saw**, the thesis's sets and the baseline included.", "",
        f"Baseline {r['points'][[p['kind'] for p in r['points']].index('baseline')]['source']}: p95 peak "
        f"{num(b['p95_peak_abs_error_mm'])} mm, median TV {num(b['median_u_total_variation'])} T/m, wall contact "
        f"{percent(b['wall_contact_fraction'])}. TV vs baseline: how many times the point's median TV is below "
        "(better) or above (worse) the baseline's. Pareto: no other point (of any placement) has both a lower "
        "p95 peak and a lower median TV.", "",
    ]
    lines += markdown_table(["point", "placement", "cap (mm)", "p95 peak (mm)", "wall contact", "median TV (T/m)",
                             "TV vs baseline", "Pareto", "placement front", "tuning p95 (mm)"],
                            [_point_cells(p) for p in r["points"]])
    lines += ["", "## Fronts per placement", ""]
    lines += [f"- **{p}**: " + ", ".join(_distinct(r, f)) for p, f in r["fronts"].items()]
    lines += ["", "Caps whose searches kept the same set are one point, named once (`caps 0.55, 0.65 mm`).", ""]
    lines += [f"Observer prior: `{r['observer_prior']}`. Runtime: {num(r['runtime_s'])} s.", ""]
    return "\n".join(lines)


def _point_cells(p):
    """The cells of a point's row in ``frontier.md``."""
    t = p["tuning"]
    tp = "" if t is None else num(t["p95_peak_mm"]) + ("" if t["feasible"] else " (cap not met)")
    return [p["label"], p["placement"], "" if p["cap_mm"] is None else num(p["cap_mm"]), num(p["p95_peak_mm"]),
            percent(p["wall_contact_fraction"]), num(p["median_tv"]), _cut_words(p, short=True),
            "**yes**" if p["pareto"] else "no", "yes" if p["pareto_in_placement"] else "no", tp]


def _cut_words(p, short=False):
    """A point's TV cut in words: ``baseline``, ``11.45× better than (below) the baseline``, …"""
    from .filter_comparison import tv_ratio_words

    return tv_ratio_words(p["tv_cut"], p["kind"] == "baseline", short=short)


def _settings_key(p):
    return repr(sorted(p["settings"].items(), key=lambda kv: kv[0]))


def _merged_label(pts):
    """One label for points that are one set: ``observer caps 0.55, 0.65, 0.75 mm`` for a placement's caps."""
    if len(pts) > 1 and all(q["kind"] == "tuned" and q["placement"] == pts[0]["placement"] for q in pts):
        caps = ", ".join(f"{q['cap_mm']:g}" for q in pts)
        return f"{pts[0]['placement']} caps {caps} mm"
    return " = ".join(q["label"] for q in pts)


def _distinct(r, labels):
    """``labels`` of ``r``'s points with the points that are one set merged into one label, in order."""
    by_label = {p["label"]: p for p in r["points"]}
    groups = {}
    for lbl in labels:
        groups.setdefault(_settings_key(by_label[lbl]), []).append(by_label[lbl])
    return [_merged_label(pts) for pts in groups.values()]


def pareto_lines(r: Mapping[str, Any]) -> list[str]:
    """The command line's lines of the points Pareto-optimal over all placements, each distinct point once.

    Caps whose searches kept the same set are one point (judged once, the same numbers): it is printed
    once, its caps named together (``observer caps 0.55, 0.65, 0.75 mm``).

    Parameters
    ----------
    r : dict
        A result of :func:`~mrcontrol.studies.frontier.frontier`.

    Returns
    -------
    list of str
        ``Pareto: <point> p95 peak … mm, median TV … T/m, <factor>× better than (below) the baseline,
        wall contact … %``, in the order of ``r["points"]``.
    """
    groups: dict[Any, list[dict[str, Any]]] = {}
    for p in r["points"]:
        if p["pareto"]:
            groups.setdefault(_settings_key(p), []).append(p)
    lines = []
    for pts in groups.values():
        p = pts[0]
        lines.append(f"Pareto: {_merged_label(pts):<34} p95 peak {num(p['p95_peak_mm'])} mm, median TV "
                     f"{num(p['median_tv'])} T/m, {_cut_words(p)}, wall contact {percent(p['wall_contact_fraction'])}")
    return lines


def _draw_point(axes, p, color):
    """One judged point in both panels: p95 peak (top) and wall-contact % (bottom) against its median TV."""
    x, y = p["median_tv"], p["p95_peak_mm"]
    if not (math.isfinite(x) and math.isfinite(y) and x > 0 and y > 0):
        return
    for ax, v in zip(axes, (y, 100 * p["wall_contact_fraction"])):
        if p["kind"] == "tuned":
            ax.plot([x], [v], "o", color=color, mfc=color if p["pareto_in_placement"] else "white", ms=6, zorder=3)
        elif p["kind"] == "thesis":
            ax.plot([x], [v], "*", color=color, mec="k", ms=14, zorder=4)
        else:
            ax.plot([x], [v], "X", color="k", ms=11, zorder=4)
        if p["pareto"]:
            ax.plot([x], [v], "o", ms=16, mfc="none", mec="k", mew=1.6, zorder=5)


def _new_panels(ax):
    """The figure and its two panels (fronts above, wall contact below, one shared TV axis)."""
    import matplotlib.pyplot as plt
    from matplotlib.axes import Axes

    if ax is None:
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8.5, 8.4), height_ratios=(3.0, 1.25),
                                 constrained_layout=True)
        return fig, list(axes), True
    axes = list(np.ravel(np.asarray(ax, dtype=object)))
    if len(axes) != 2 or not all(isinstance(a, Axes) for a in axes):
        raise ParameterError(f"ax = {ax!r}: must be 2 matplotlib Axes in a sequence (the fronts, the wall "
                             "contact), or None for a new figure")
    return axes[0].figure, axes, False


def _legend_handles(r, colors):
    from matplotlib.lines import Line2D

    hs = [Line2D([], [], color=colors[p], marker="o", lw=1.2, label=f"{p}: its own front")
          for p in r["fronts"] if p in colors]
    return hs + [
        Line2D([], [], ls="", marker="o", color="0.3", label="tuned point (filled: on its placement's front)"),
        Line2D([], [], ls="", marker="o", color="0.3", mfc="white", label="tuned point off its placement's front"),
        Line2D([], [], ls="", marker="*", color="0.6", mec="k", ms=12, label="thesis's set (colour: placement)"),
        Line2D([], [], ls="", marker="X", color="k", ms=9, label="baseline (Fig. 3-12b, no filter)"),
        Line2D([], [], ls="", marker="o", ms=13, mfc="none", mec="k", mew=1.6,
               label="Pareto-optimal over all placements"),
        Line2D([], [], color="C3", ls="--", lw=1.2, label=f"wall {WALL_MM:g} mm")]


def plot_frontier(r: Mapping[str, Any], ax: Any = None) -> Figure:
    """The frontier in two panels sharing the median TV axis (T/m, log): the held-out p95 peak (mm, log)
    above, with each placement's front, the thesis's sets (stars), the baseline (X), the points
    Pareto-optimal over all placements (black rings) and the 0.7 mm wall; the held-out wall-contact
    fraction (%) of every point below. A Figure.

    Parameters
    ----------
    r : dict
        A result of :func:`~mrcontrol.studies.frontier.frontier`.
    ax : sequence of 2 matplotlib Axes, optional
        The Axes to draw the two panels into (default: a new figure).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ParameterError
        For an ``ax`` that is not 2 Axes.
    """
    from ..plotting import plain_log_axis, wrapped_title

    fig, (ax, axw), own = _new_panels(ax)
    colors = {p: f"C{i}" for i, p in enumerate(PLACEMENTS)}
    for p, labels in r["fronts"].items():
        front = [q for lbl in labels for q in r["points"] if q["label"] == lbl and math.isfinite(q["median_tv"])]
        for a, key, scale, lw in ((ax, "p95_peak_mm", 1.0, 1.2), (axw, "wall_contact_fraction", 100.0, 0.8)):
            a.plot([q["median_tv"] for q in front], [scale * q[key] for q in front], "-", color=colors[p], lw=lw)
    for p in r["points"]:
        _draw_point((ax, axw), p, colors[p["placement"]])
    ax.axhline(WALL_MM, color="C3", ls="--", lw=1.2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    for a in (ax, axw):
        a.autoscale_view()
    axw.set_ylim(-5, 105)
    plain_log_axis(ax.xaxis)
    plain_log_axis(ax.yaxis)
    if axw.get_shared_x_axes().joined(ax, axw):
        ax.tick_params(labelbottom=False)
    else:
        axw.set_xscale("log")
        axw.set_xlim(ax.get_xlim())
        plain_log_axis(axw.xaxis)
    axw.set_xlabel("median u total variation Σ|Δu*| (T/m), held-out seeds")
    ax.set_ylabel("p95 of peak |e| (mm)")
    axw.set_ylabel("wall contact (%)")
    ax.set_title(wrapped_title("Filter placements under noise: p95 peak and wall contact against chattering",
                        f"scenario {r['scenario_label']}; {len(r['held_out_seeds'])} held-out seeds, tuned on "
                        f"{len(r['tuning_seeds'])}"), fontsize=9)
    for a in (ax, axw):
        a.grid(True, which="major", alpha=0.3)
        a.grid(True, which="minor", alpha=0.12)
    handles = _legend_handles(r, colors)
    if own:
        fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=7, frameon=False)
    else:
        axw.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False)
    return fig


def write_frontier(r: Mapping[str, Any], out: str | os.PathLike[str]) -> dict[str, str]:
    """Write ``frontier.json``, ``frontier.md``, ``frontier.csv`` and ``frontier.png`` into ``out``.

    Everything is rendered in memory first, then each file is written whole or not at all (a temporary
    file beside it, then a rename), so a failure while rendering leaves no file behind.

    Parameters
    ----------
    r : dict
        A result of :func:`~mrcontrol.studies.frontier.frontier`.
    out : path-like
        The directory to write into (made if missing).

    Returns
    -------
    dict
        ``json``, ``md``, ``csv`` and ``png``: the paths written.
    """
    from ..plotting import png_bytes

    texts = {"json": _io.to_json(r), "md": frontier_markdown(r), "csv": frontier_csv(r)}
    png = png_bytes(plot_frontier(r))
    os.makedirs(out, exist_ok=True)
    paths = {k: os.path.join(out, f"frontier.{k}") for k in ("json", "md", "csv", "png")}
    _io.write_bytes(paths["png"], png, suffix=".png")
    for k, text in texts.items():
        _io.write_text(paths[k], text)
    return paths
