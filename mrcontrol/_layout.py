"""The block graph of a loop and its matplotlib picture (private: :mod:`mrcontrol.drawing` is the API).

:func:`graph` reads the :func:`~mrcontrol.wiring.connections` of a loop as a graph of blocks: one edge per
block pair that ``connect_map`` connects, labelled with its signals (``p[0], p[1]`` read ``p``), and the
loop inputs and outputs each block takes and provides. Feedback edges are the edges that a depth-first
search (from the blocks the loop's inputs enter, then from those nothing feeds) finds going back to a
block on its path. The DOT and Mermaid texts of :mod:`mrcontrol.drawing` are written from this graph.

:func:`draw` lays the graph out and draws it with matplotlib alone. Without the feedback edges and the
self-loops the graph is acyclic, and its longest paths give the layers (columns) of the drawing; a
longest path runs along the middle row, blocks with no inputs sit above it, the others below. Edges that
would cross a block, and the feedback edges (red), are routed in lanes above or below the blocks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .blocks.kernel import base_name
from .wiring import connections

if TYPE_CHECKING:
    import control
    from matplotlib.axes import Axes

#: Colours: blocks, forward wiring, feedback wiring.
BOX, INK, FEEDBACK = "#eef3fb", "#2c3e50", "#b03a2e"


# ---------------------------------------------------------------------------------------------------
# The block graph

class Graph(NamedTuple):
    """A loop as a graph of blocks (blocks are indices into ``blocks``, in ``syslist`` order)."""

    name: str
    blocks: tuple               # unique block names
    edges: dict                 # (source index, destination index) -> [wire label, ...], sorted by pair
    feedback: frozenset         # the pairs drawn as feedback
    inputs: dict                # block index -> [loop input base names]
    outputs: dict               # block index -> [loop output base names]




def _add(items, item):
    if item not in items:
        items.append(item)


def _wire(c):
    src, dst = base_name(c.source_signal), base_name(c.destination_signal)
    text = src if src == dst else f"{src}\u2192{dst}"
    return text if c.gain == 1 else ("-" if c.gain == -1 else f"{c.gain:g}*") + text


def graph(loop: control.InterconnectedSystem) -> Graph:
    """The block graph of a loop: its edges with their wire labels, feedback edges, loop inputs and outputs.

    Parameters
    ----------
    loop : control.InterconnectedSystem

    Returns
    -------
    Graph
    """
    conns = connections(loop)
    index = {name: i for i, name in enumerate(conns.blocks)}
    edges: dict[tuple[int, int], list[str]] = {}
    inputs: dict[int, list[str]] = {}
    outputs: dict[int, list[str]] = {}
    for c in conns:
        if c.kind == "input":
            _add(inputs.setdefault(index[c.destination], []), base_name(c.source_signal))
        elif c.kind == "output":
            _add(outputs.setdefault(index[c.source], []), base_name(c.destination_signal))
        else:
            _add(edges.setdefault((index[c.source], index[c.destination]), []), _wire(c))
    edges = dict(sorted(edges.items()))
    feedback = _feedback(len(conns.blocks), list(edges), sorted(inputs))
    return Graph(conns.name, conns.blocks, edges, feedback, inputs, outputs)


def _feedback(n, pairs, entries=()):
    """The back edges of a depth-first search that starts from the blocks the loop's inputs enter
    (``entries``), then from those no block feeds, then from the rest, each in index order."""
    succ, fed = [[] for _ in range(n)], set()
    for s, d in pairs:
        if s != d:
            succ[s].append(d)
            fed.add(d)
    state, back = [0] * n, set()                # 0 unseen, 1 on the search path, 2 done

    def visit(v):
        state[v] = 1
        for w in succ[v]:
            if state[w] == 1:
                back.add((v, w))
            elif state[w] == 0:
                visit(w)
        state[v] = 2

    for v in list(entries) + [v for v in range(n) if v not in fed] + list(range(n)):
        if state[v] == 0:
            visit(v)
    return frozenset(back)


def node_text(g: Graph, v: int, newline: str) -> str:
    """Block ``v``'s label: its name, then the loop inputs and outputs it takes and gives, one a line.

    Parameters
    ----------
    g : Graph
    v : int
        The block's index.
    newline : str
        What separates the lines.
    """
    parts = []
    if g.inputs.get(v):
        parts.append("in: " + ", ".join(g.inputs[v]))
    if g.outputs.get(v):
        parts.append("out: " + ", ".join(g.outputs[v]))
    return newline.join([g.blocks[v]] + parts)


# ---------------------------------------------------------------------------------------------------
# The matplotlib drawing

#: Inches per data unit of the drawing (a block is about 1.5 units wide).
_SCALE = 0.7
_LANE = 0.42


class _Layout(NamedTuple):
    graph: Graph
    layer: list                 # column of each block
    row: list                   # 0: the main chain; > 0 above it (sources); < 0 below it
    w2: float                   # half width and half height of a block
    h2: float
    dx: float                   # column and row pitch
    dy: float
    text: list                  # (name, [lines naming the loop inputs and outputs]) per block

    def xy(self, v):
        return self.layer[v] * self.dx, self.row[v] * self.dy

    def free(self, v, side):
        """Nothing is stacked above (side 1) or below (side -1) block v in its column."""
        return not any(self.layer[u] == self.layer[v] and (self.row[u] - self.row[v]) * side > 0
                       for u in range(len(self.row)))


def _topological(n, dag):
    indeg = [0] * n
    for _, d in dag:
        indeg[d] += 1
    ready, order = [v for v in range(n) if not indeg[v]], []
    while ready:
        v = min(ready)
        ready.remove(v)
        order.append(v)
        for s, d in dag:
            if s == v:
                indeg[d] -= 1
                if not indeg[d]:
                    ready.append(d)
    return order


def _layers(g):
    """Longest-path layers of the graph without its feedback edges and self-loops; a block with no
    inputs then moves right, to just before its nearest consumer."""
    n = len(g.blocks)
    dag = [e for e in g.edges if e[0] != e[1] and e not in g.feedback]
    order = _topological(n, dag)
    depth = [0] * n
    for v in order:
        for s, d in dag:
            if s == v:
                depth[d] = max(depth[d], depth[v] + 1)
    layer, fed = list(depth), {d for s, d in g.edges if s != d}
    for v in reversed(order):
        nxt = [layer[d] for s, d in dag if s == v]
        if v not in fed and nxt:
            layer[v] = min(nxt) - 1
    return dag, depth, layer


def _rows(g, dag, depth, layer):
    """Row 0 for a longest path (the main chain); blocks with no inputs above it, the others below."""
    n = len(g.blocks)
    if not n:
        return []
    degree = [sum(v in e for e in g.edges) for v in range(n)]
    v = max(range(n), key=lambda u: (depth[u], degree[u], -u))
    row = {v: 0}
    while depth[v]:
        v = max((s for s, d in dag if d == v and depth[s] == depth[v] - 1), key=lambda u: (degree[u], -u))
        row[v] = 0
    fed, taken = {d for s, d in g.edges if s != d}, {(layer[u], 0) for u in row}
    for u in range(n):
        if u not in row:
            step = 1 if u not in fed else -1
            r = step
            while (layer[u], r) in taken:
                r += step
            row[u] = r
            taken.add((layer[u], r))
    return [row[u] for u in range(n)]


def _wrap(items, width):
    """Join ``items`` with ", " into lines of about ``width`` characters."""
    lines = []
    for item in items:
        if lines and len(lines[-1]) + 2 + len(item) <= width:
            lines[-1] += ", " + item
        else:
            lines.append(item)
    return [line + "," for line in lines[:-1]] + lines[-1:]


def _layout(g):
    dag, depth, layer = _layers(g)
    row = _rows(g, dag, depth, layer)
    text = []
    for v, name in enumerate(g.blocks):
        lines = []
        for head, names in (("in: ", g.inputs.get(v)), ("out: ", g.outputs.get(v))):
            if names:
                lines += _wrap([head + names[0]] + names[1:], 20)
        text.append((name, lines))
    n_lines = max((len(lines) for _, lines in text), default=0)
    width = max([1.5] + [0.13 * len(name) + 0.45 for name, _ in text]
                + [0.1 * len(line) + 0.4 for _, lines in text for line in lines])
    labels = [line for items in g.edges.values() for line in _wrap(items, 16)]
    gap = max([1.4] + [0.1 * len(line) + 0.5 for line in labels])
    height = 0.5 + 0.2 * n_lines
    return _Layout(g, layer, row, width / 2, height / 2, width + gap, height + 0.75, text)


def _shown(text):
    """A block's or signal's name as matplotlib draws it literally, line by line (no mathtext)."""
    from .plotting import literal_text
    return "\n".join(literal_text(line) for line in str(text).split("\n"))


def _draw_box(ax, lay, v):
    from matplotlib.patches import FancyBboxPatch
    x, y = lay.xy(v)
    box = FancyBboxPatch((x - lay.w2, y - lay.h2), 2 * lay.w2, 2 * lay.h2, zorder=2, lw=1.2, fc=BOX, ec=INK,
                         boxstyle="round,pad=0,rounding_size=0.12")
    ax.add_patch(box)
    name, lines = lay.text[v]
    name_y = y + 0.1 * len(lines)
    ax.text(x, name_y, _shown(name), ha="center", va="center", fontsize=10, weight="bold", color=INK, zorder=3)
    if lines:
        ax.text(x, name_y - 0.15, _shown("\n".join(lines)), ha="center", va="top", fontsize=7, color="#4a5a6a",
                linespacing=1.1, zorder=3)
    return box


def _arrow(ax, color, verts=None, **kw):
    from matplotlib.patches import FancyArrowPatch
    from matplotlib.path import Path
    path = {"path": Path(verts)} if verts is not None else {}
    ax.add_patch(FancyArrowPatch(**path, **kw, arrowstyle="-|>", mutation_scale=11, color=color, lw=1.1,
                                 shrinkA=0, shrinkB=0, zorder=1))


def _label(ax, xy, text, color, boxed):
    bbox = dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.9) if boxed else None
    ax.text(*xy, _shown(text), fontsize=8, family="monospace", color=color, ha="center", zorder=4,
            va="center" if boxed else "bottom", linespacing=1.1, bbox=bbox)


def _blocked(lay, a, b):
    """The straight line between the centres of blocks a and b crosses another block."""
    (xa, ya), (xb, yb) = lay.xy(a), lay.xy(b)
    for t in np.linspace(0.0, 1.0, 41)[1:-1]:
        px, py = xa + t * (xb - xa), ya + t * (yb - ya)
        for v in range(len(lay.row)):
            x, y = lay.xy(v)
            if v not in (a, b) and abs(px - x) < lay.w2 + 0.1 and abs(py - y) < lay.h2 + 0.1:
                return True
    return False


def _straight(ax, lay, boxes, a, b, text):
    (xa, ya), (xb, yb) = lay.xy(a), lay.xy(b)
    _arrow(ax, INK, posA=(xa, ya), posB=(xb, yb), patchA=boxes[a], patchB=boxes[b])
    middle = ((xa + xb) / 2, (ya + yb) / 2 + (0.06 if ya == yb else 0.0))
    _label(ax, middle, text, INK, boxed=ya != yb)
    return [middle]


def _self_loop(ax, lay, v, text):
    x, y = lay.xy(v)
    side = 1 if lay.free(v, 1) else -1
    y0, y1 = y + side * lay.h2, y + side * (lay.h2 + 0.4)
    _arrow(ax, INK, [(x + 0.3, y0), (x + 0.3, y1), (x - 0.3, y1), (x - 0.3, y0)])
    ax.text(x, y1 + side * 0.05, _shown(text), fontsize=8, family="monospace", color=INK, ha="center",
            va="bottom" if side > 0 else "top", zorder=4)
    return [(x - 0.6, y1 + side * 0.35), (x + 0.6, y1 + side * 0.35)]


def _port(lay, v, side, off, toward, channel):
    """Points from block v's boundary to the vertical channel of a routed edge: through its top (side 1)
    or bottom (side -1) when nothing is stacked there, else out of its right (toward 1) or left side."""
    x, y = lay.xy(v)
    if lay.free(v, side):
        return [(x + off, y + side * lay.h2)]
    level = y + side * lay.h2 * 0.5 + off * 0.3
    return [(x + toward * lay.w2, level), (x + toward * (lay.w2 + channel), level)]


def _offsets(lay, routes):
    """Where each routed edge meets its blocks, spread so that nested routes do not cross."""
    ports = {}
    for edge, side, lane in routes:
        leftward = lay.layer[edge[1]] < lay.layer[edge[0]]
        ports.setdefault((edge[0], side, "out"), []).append((lane, leftward, edge))
        ports.setdefault((edge[1], side, "in"), []).append((lane, leftward, edge))
    offsets = {}
    for (_v, _side, role), items in ports.items():
        items.sort()
        spread = min(0.22, 1.6 * lay.w2 / len(items))
        for i, (_, leftward, edge) in enumerate(items):
            sign = 1 if leftward == (role == "out") else -1
            offsets[edge, role] = sign * (i - (len(items) - 1) / 2) * spread
    return offsets


def _draw_routes(ax, lay, routed, points):
    """Draw edges around the blocks in lanes below them (side -1: feedback, then forward edges to or
    from a block below the main row) or above them (side 1: other forward edges that would cross a
    block); shorter spans take the inner lanes."""
    ys = [p[1] for p in points]
    base = {1: max(ys) + 0.45, -1: min(ys) - 0.45}
    lane = {}
    for side in (1, -1):
        group = sorted((edge for edge, s, _ in routed if s == side),
                       key=lambda e: (e not in lay.graph.feedback, abs(lay.layer[e[0]] - lay.layer[e[1]]), e))
        lane.update({edge: k for k, edge in enumerate(group)})
    offsets = _offsets(lay, [(edge, side, lane[edge]) for edge, side, _ in routed])
    drawn = []
    for edge, side, text in routed:
        y, channel = base[side] + side * _LANE * lane[edge], 0.25 + 0.12 * lane[edge]
        start = _port(lay, edge[0], side, offsets[edge, "out"], 1, channel)
        end = _port(lay, edge[1], side, offsets[edge, "in"], -1, channel)
        verts = start + [(start[-1][0], y), (end[-1][0], y)] + end[::-1]
        color = FEEDBACK if edge in lay.graph.feedback else INK
        _arrow(ax, color, verts)
        _label(ax, ((start[-1][0] + end[-1][0]) / 2, y), text, color, boxed=True)
        drawn += verts + [(start[-1][0], y + side * 0.2)]
    return drawn




def draw(g: Graph, ax: Axes | None = None) -> Axes:
    """Draw the block graph ``g`` (from :func:`graph`) with matplotlib; what ``drawing.draw_diagram`` does.

    Parameters
    ----------
    g : Graph
    ax : matplotlib.axes.Axes, optional
        Default: a new ``matplotlib.figure.Figure`` sized to the drawing (``_SCALE`` inch per unit).

    Returns
    -------
    matplotlib.axes.Axes
    """
    lay, fig = _layout(g), None
    if ax is None:
        from matplotlib.figure import Figure
        fig = Figure()
        ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    boxes = {v: _draw_box(ax, lay, v) for v in range(len(g.blocks))}
    points = [(x + sx * lay.w2, y + sy * lay.h2) for x, y in map(lay.xy, boxes) for sx in (-1, 1) for sy in (-1, 1)]
    routed = []
    for (a, b), labels in g.edges.items():
        if a == b:
            points += _self_loop(ax, lay, a, ", ".join(labels))
        elif (a, b) in g.feedback or _blocked(lay, a, b):
            below = (a, b) in g.feedback or min(lay.row[a], lay.row[b]) < 0
            routed.append(((a, b), -1 if below else 1, ", ".join(labels)))
        else:
            points += _straight(ax, lay, boxes, a, b, "\n".join(_wrap(labels, 16)))
    points += _draw_routes(ax, lay, routed, points or [(0.0, 0.0)])
    (x0, y0), (x1, y1) = np.min(points or [(0.0, 0.0)], axis=0) - 0.35, np.max(points or [(0.0, 0.0)], axis=0) + 0.35
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    if fig is not None:
        fig.set_size_inches((x1 - x0) * _SCALE, (y1 - y0) * _SCALE)
    return ax
