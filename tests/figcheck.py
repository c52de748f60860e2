"""What a reader would see wrong in a matplotlib figure, from its artists' bounding boxes.

Each test that draws a figure calls :func:`problems` (or :func:`assert_readable`) on it. The checks:

- **clipped**: a visible, non-empty text reaches outside the figure (the saved PNG cuts it);
- **overlap**: two visible texts overlap each other by more than a pixel (tick labels, titles, axis
  labels, legend entries, annotations: every pair);
- **covers**: a legend covers plotted data: a data point of a line or of a scatter in its axes, or any
  cell of an image or mesh in its axes;
- **tick**: a tick label a reader would not write, such as ``6×10⁰`` on a log axis.

The checks use ``Artist.get_window_extent`` after a draw, in display pixels, so they see the figure as
saved with ``bbox_inches=None`` (mrcontrol's :func:`~mrcontrol.plotting.save_figure`).
"""

import itertools
import re

import numpy as np
from matplotlib.collections import PathCollection, QuadMesh
from matplotlib.image import AxesImage
from matplotlib.lines import Line2D
from matplotlib.text import Text

__all__ = ["problems", "assert_readable"]

#: Pixels two boxes may share before they count as overlapping (antialiasing, rounding).
TOLERANCE = 1.0
_BAD_TICK = re.compile(r"\\times\s*10\^\{?0\}?(?![0-9])|×10⁰")


def _texts(fig):
    """Every visible text of ``fig`` with a non-empty string, with its display box."""
    renderer = fig.canvas.get_renderer()
    out, seen = [], set()
    for t in fig.findobj(Text):  # TextArea, a legend's box around a Text, is not a Text
        if id(t) in seen or not t.get_visible() or not str(t.get_text()).strip():
            continue
        seen.add(id(t))
        if t.axes is not None and not t.axes.get_visible():
            continue
        if not _shown(t):
            continue
        box = t.get_window_extent(renderer)
        if box.width > 0 and box.height > 0:
            out.append((t, box))
    return out


def _shown(t):
    """False for a tick label matplotlib keeps but does not draw (outside the axis's view limits)."""
    for ax in t.figure.axes:
        for axis in (ax.xaxis, ax.yaxis):
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                if t in (tick.label1, tick.label2):
                    if not (tick.get_visible() and t.get_visible()):
                        return False
                    lo, hi = sorted(axis.get_view_interval())
                    loc = tick.get_loc()
                    span = (hi - lo) or 1.0
                    return lo - 1e-9 * span <= loc <= hi + 1e-9 * span
    return True


def _overlap(a, b):
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w > TOLERANCE and h > TOLERANCE


def _label(t):
    return repr(str(t.get_text())[:40])


def _text_problems(fig):
    texts = _texts(fig)
    found = []
    W, H = fig.bbox.width, fig.bbox.height
    for t, box in texts:
        if box.x0 < -TOLERANCE or box.y0 < -TOLERANCE or box.x1 > W + TOLERANCE or box.y1 > H + TOLERANCE:
            found.append(f"clipped: {_label(t)} at {box.bounds} in a {W:.0f}x{H:.0f} figure")
    for (t1, b1), (t2, b2) in itertools.combinations(texts, 2):
        if _overlap(b1, b2):
            found.append(f"overlap: {_label(t1)} and {_label(t2)}")
    for ax in fig.axes:
        labels = [ax.get_xticklabels(minor=m) + ax.get_yticklabels(minor=m) for m in (False, True)]
        for tick in labels[0] + labels[1]:
            if tick.get_visible() and _BAD_TICK.search(str(tick.get_text())):
                found.append(f"tick: {_label(tick)}")
    return found


def _data_points(ax):
    """Display coordinates of the plotted data of ``ax`` (lines' vertices, scatter offsets)."""
    pts = []
    for line in ax.get_lines():
        if isinstance(line, Line2D) and line.get_visible() and line.get_label() != "_nolegend_":
            xy = np.column_stack([np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)])
            if len(xy) and not _is_guide(line, ax):
                pts.append(line.get_transform().transform(xy))
    for coll in ax.collections:
        if isinstance(coll, PathCollection) and coll.get_visible():
            off = coll.get_offsets()
            if len(off):
                pts.append(coll.get_offset_transform().transform(np.asarray(off, float)))
    return np.vstack(pts) if pts else np.zeros((0, 2))


def _is_guide(line, ax):
    """A horizontal or vertical reference line spanning the axes (axhline/axvline): legends may cross it."""
    return line.get_transform() not in (ax.transData,) and len(line.get_xdata()) == 2


def _legend_problems(fig):
    renderer = fig.canvas.get_renderer()
    found = []
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None or not leg.get_visible():
            continue
        box = leg.get_window_extent(renderer)
        pts = _data_points(ax)
        inside = (pts[:, 0] > box.x0) & (pts[:, 0] < box.x1) & (pts[:, 1] > box.y0) & (pts[:, 1] < box.y1)
        if np.any(inside & np.all(np.isfinite(pts), axis=1)):
            found.append(f"covers: the legend of {ax.get_title()!r} covers {int(np.sum(inside))} data points")
        if any(isinstance(a, (AxesImage, QuadMesh)) for a in ax.get_children()):
            if _overlap(box, ax.get_window_extent(renderer)):
                found.append(f"covers: the legend of {ax.get_title()!r} lies on the image's cells")
    return found


def problems(fig):
    """Every readability problem of ``fig`` (a list of one-line strings; empty when none)."""
    fig.canvas.draw()
    return _text_problems(fig) + _legend_problems(fig)


def assert_readable(fig):
    """Fail with every problem of ``fig`` listed."""
    found = problems(fig)
    if found:
        raise AssertionError("the figure is not readable:\n  " + "\n  ".join(found))
