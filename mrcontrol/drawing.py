"""The block diagram of a loop, drawn from the live interconnection.

Everything here reads a :class:`control.InterconnectedSystem` only through its ``syslist``, its
``connect_map``, ``input_map`` and ``output_map`` and its signal labels: the matrices the simulation
itself uses. It therefore draws any loop, the one :func:`~mrcontrol.diagram.build_loop` builds or one a
user wires with :func:`control.interconnect`. (python-control's ``connection_table`` matches signals by
name instead, so for Fig. 3-1 it shows ``ctrl.u`` going to the plant and ``u_cmd`` with no source.)

* :func:`connections` (and :func:`connections_text`): one record per nonzero entry of ``connect_map``,
  plus the loop's external inputs and outputs.
* :func:`diagram_dot`, :func:`diagram_mermaid`: Graphviz and Mermaid text; one node per block, one edge
  per block pair that ``connect_map`` connects, labelled with its signals (``p[0], p[1]`` read ``p``).
* :func:`draw_diagram`: a layered picture drawn with matplotlib alone.
* :func:`diagram`: all of them; with ``out`` it writes ``diagram.dot``, ``diagram.mmd`` and
  ``diagram.svg``, the SVG carrying the SHA-256 of the DOT text (:func:`embedded_dot_sha256`), so a
  committed picture can be checked for being current without comparing pixels.

Feedback edges are the edges that a depth-first search (from the blocks the loop's inputs enter, then
from those nothing feeds) finds going back to a block on its path. Without them and the self-loops the
graph is acyclic, and its longest paths give the layers of the drawing. DOT draws them with
``constraint=false``, Mermaid dotted, matplotlib in red below the blocks.
"""

import hashlib
import io
import os
import re
import shutil
import subprocess
from typing import NamedTuple

import control
import numpy as np

from ._io import output_dir, write_text
from .errors import MrcontrolError, ParameterError

__all__ = ["Connection", "Connections", "Diagram", "connections", "connections_text", "diagram",
           "diagram_dot", "diagram_mermaid", "diagram_svg", "draw_diagram", "embedded_dot_sha256"]

#: Colours: blocks, forward wiring, feedback wiring.
_BOX, _INK, _FEEDBACK = "#eef3fb", "#2c3e50", "#b03a2e"
_ENGINES = ("auto", "dot", "matplotlib")
_DIGEST = re.compile(r"DOT sha256 ([0-9a-f]{64})")


class Connection(NamedTuple):
    """One signal path of a loop: ``destination.destination_signal`` receives ``gain * source.source_signal``.

    ``kind`` is ``"connection"`` (a nonzero entry of ``connect_map``: a block output feeds a block
    input), ``"input"`` (an entry of ``input_map``: ``source`` is None and ``source_signal`` is the
    loop's input label) or ``"output"`` (an entry of ``output_map``: ``destination`` is None and
    ``destination_signal`` is the loop's output label; the source signal is a block output, or a block
    input when the loop exposes one).
    """

    source: object              #: block name (str), or None for an input of the loop
    source_signal: str
    destination: object         #: block name (str), or None for an output of the loop
    destination_signal: str
    gain: float = 1.0
    kind: str = "connection"

    def __str__(self):
        gain = "" if self.gain == 1 else f"  (gain {self.gain:g})"
        return f"{_end(self.source, self.source_signal, 'input')} -> " \
               f"{_end(self.destination, self.destination_signal, 'output')}{gain}"


def _end(block, signal, outside):
    return f"{outside} {signal}" if block is None else f"{block}.{signal}"


class Connections(list):
    """The :class:`Connection` records of one loop, a list whose ``str`` is :func:`connections_text`."""

    def __init__(self, records=(), name="", blocks=()):
        """Make the list.

        Parameters
        ----------
        records : iterable of Connection
        name : str
            The loop's name.
        blocks : sequence of str
            Its block names, in ``syslist`` order.
        """
        super().__init__(records)
        self.name, self.blocks = name, tuple(blocks)

    def __str__(self):
        lines = [f"{self.name or 'loop'}: {len(self.blocks)} blocks ({', '.join(self.blocks)})"]
        for kind, title in (("input", "inputs of the loop"), ("connection", "connections (connect_map)"),
                            ("output", "outputs of the loop")):
            group = [c for c in self if c.kind == kind]
            lines.append(f"{title}: {len(group) or 'none'}")
            left = [_end(c.source, c.source_signal, "input") for c in group]
            width = max(map(len, left), default=0)
            for c, text in zip(group, left):
                gain = "" if c.gain == 1 else f"  (gain {c.gain:g})"
                lines.append(f"  {text.ljust(width)} -> {_end(c.destination, c.destination_signal, 'output')}{gain}")
        return "\n".join(lines)


class Diagram(NamedTuple):
    """What :func:`diagram` returns: the texts, the DOT text's SHA-256 and the files written."""

    dot: str
    mermaid: str
    sha256: str                 #: hex SHA-256 of ``dot`` (UTF-8), as embedded in the SVG
    connections: Connections
    files: tuple = ()           #: paths written (``out`` given), else empty


def _check(loop):
    if not isinstance(loop, control.InterconnectedSystem):
        kind = type(loop).__name__
        fix = ("pass mrcontrol.build_loop(scenario) instead of the scenario" if kind == "Scenario" else
               "build one with mrcontrol.build_loop(scenario) or control.interconnect([...])")
        raise ParameterError(f"loop = {kind}: expected a control.InterconnectedSystem; {fix}")
    n_in = sum(s.ninputs for s in loop.syslist)
    n_out = sum(s.noutputs for s in loop.syslist)
    shapes = {"connect_map": (loop.connect_map.shape, (n_in, n_out)),
              "input_map": (loop.input_map.shape[:1], (n_in,)),
              "output_map": (loop.output_map.shape[1:], (n_out + n_in,))}
    for what, (got, want) in shapes.items():
        if tuple(got) != want:
            raise ParameterError(f"loop.{what}: shape {getattr(loop, what).shape} does not match the "
                                 f"signals of loop.syslist ({n_in} inputs, {n_out} outputs); rebuild the loop "
                                 "with control.interconnect")


def _block_names(loop):
    """Unique block names in ``syslist`` order (a repeated name gets ``_1``, ``_2``, as python-control does)."""
    names, seen = [], {}
    for sys in loop.syslist:
        name = sys.name or "sys"
        names.append(name if name not in seen else f"{name}_{seen[name]}")
        seen[name] = seen.get(name, 0) + 1
    return names


def connections(loop):
    """The connections of a loop as its maps hold them: who feeds each block input, with what gain.

    One record per nonzero entry of ``loop.connect_map`` (kind ``"connection"``, ordered by the input
    they feed), after the loop's inputs (``input_map``) and before its outputs (``output_map``).

    Parameters
    ----------
    loop : control.InterconnectedSystem
        From :func:`~mrcontrol.diagram.build_loop` or :func:`control.interconnect`.

    Returns
    -------
    Connections
        A list of :class:`Connection`; ``str()`` of it is the table of :func:`connections_text`.

    Examples
    --------
    >>> import mrcontrol as mr
    >>> [str(c) for c in connections(mr.build_loop()) if c.destination == "plant"]
    ['sat.u_sat[0] -> plant.u[0]', 'flow.v_f[0] -> plant.v_f[0]', 'dist.d[0] -> plant.d[0]']
    """
    _check(loop)
    names = _block_names(loop)
    ins = [(names[b], lbl) for b, s in enumerate(loop.syslist) for lbl in s.input_labels]
    outs = [(names[b], lbl) for b, s in enumerate(loop.syslist) for lbl in s.output_labels]
    records = [Connection(None, loop.input_labels[j], *ins[i], float(loop.input_map[i, j]), "input")
               for j, i in zip(*np.nonzero(loop.input_map.T))]
    records += [Connection(*outs[k], *ins[i], float(loop.connect_map[i, k]))
                for i, k in zip(*np.nonzero(loop.connect_map))]
    stacked = outs + ins
    records += [Connection(*stacked[k], None, loop.output_labels[o], float(loop.output_map[o, k]), "output")
                for o, k in zip(*np.nonzero(loop.output_map))]
    return Connections(records, loop.name, names)


def connections_text(loop):
    """The connection table of a loop as text: inputs, connections (``source -> destination``), outputs.

    Parameters
    ----------
    loop : control.InterconnectedSystem

    Examples
    --------
    >>> import mrcontrol as mr
    >>> print(connections_text(mr.build_loop()))        # doctest: +ELLIPSIS
    loop: 9 blocks (traj, flow, dist, noise, sensor, ctrl, sat, plant, err)
    inputs of the loop: none
    connections (connect_map): 14
      plant.p[0]   -> sensor.p[0]
    ...
      ctrl.u[0]    -> ctrl.u_cmd[0]
      ctrl.u[0]    -> sat.u[0]
      sat.u_sat[0] -> plant.u[0]
    ...
    """
    return str(connections(loop))


# ---------------------------------------------------------------------------------------------------
# The block graph

class _Graph(NamedTuple):
    name: str
    blocks: tuple               # unique block names
    edges: dict                 # (source index, destination index) -> [wire label, ...], sorted by pair
    feedback: frozenset         # the pairs drawn as feedback
    inputs: dict                # block index -> [loop input base names]
    outputs: dict               # block index -> [loop output base names]


def _base(label):
    """``"p[0]"`` → ``"p"``: a vector signal read as one."""
    return re.sub(r"\[\d+\]$", "", label)


def _add(items, item):
    if item not in items:
        items.append(item)


def _wire(c):
    src, dst = _base(c.source_signal), _base(c.destination_signal)
    text = src if src == dst else f"{src}\u2192{dst}"
    return text if c.gain == 1 else ("-" if c.gain == -1 else f"{c.gain:g}*") + text


def _graph(loop):
    conns = connections(loop)
    index = {name: i for i, name in enumerate(conns.blocks)}
    edges, inputs, outputs = {}, {}, {}
    for c in conns:
        if c.kind == "input":
            _add(inputs.setdefault(index[c.destination], []), _base(c.source_signal))
        elif c.kind == "output":
            _add(outputs.setdefault(index[c.source], []), _base(c.destination_signal))
        else:
            _add(edges.setdefault((index[c.source], index[c.destination]), []), _wire(c))
    edges = dict(sorted(edges.items()))
    feedback = _feedback(len(conns.blocks), list(edges), sorted(inputs))
    return _Graph(conns.name, conns.blocks, edges, feedback, inputs, outputs)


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


def _node_text(g, v, newline):
    parts = []
    if g.inputs.get(v):
        parts.append("in: " + ", ".join(g.inputs[v]))
    if g.outputs.get(v):
        parts.append("out: " + ", ".join(g.outputs[v]))
    return newline.join([g.blocks[v]] + parts)


# ---------------------------------------------------------------------------------------------------
# DOT and Mermaid

def _quote(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def diagram_dot(loop):
    """Graphviz DOT text of a loop: one node per block, one edge per block pair ``connect_map`` connects.

    An edge's label lists the signals it carries (``src→dst`` where the input's name differs, a gain
    other than 1 as a factor); a node's label names the loop outputs (and inputs) it provides. Feedback
    edges carry ``constraint=false`` and are drawn red.

    Parameters
    ----------
    loop : control.InterconnectedSystem

    Examples
    --------
    >>> import mrcontrol as mr
    >>> print(diagram_dot(mr.build_loop()))               # doctest: +ELLIPSIS
    digraph "loop" {
    ...
        "traj" -> "ctrl" [label="p_d, v_d, a_d"];
    ...
        "sensor" -> "ctrl" [label="y", constraint=false, color="#b03a2e", fontcolor="#b03a2e"];
    ...
    """
    g = _graph(loop)
    lines = [f"digraph {_quote(g.name or 'loop')} {{",
             '    graph [rankdir=LR, nodesep=0.5, ranksep=0.8, fontname="Helvetica"];',
             f'    node [shape=box, style="rounded,filled", fillcolor="{_BOX}", color="{_INK}", '
             'fontname="Helvetica"];',
             f'    edge [color="{_INK}", fontname="Courier", fontsize=10];']
    lines += [f"    {_quote(name)} [label={_quote(_node_text(g, v, chr(10)))}];" for v, name in enumerate(g.blocks)]
    for (s, d), labels in g.edges.items():
        attrs = f"label={_quote(', '.join(labels))}"
        if (s, d) in g.feedback:
            attrs += f', constraint=false, color="{_FEEDBACK}", fontcolor="{_FEEDBACK}"'
        lines.append(f"    {_quote(g.blocks[s])} -> {_quote(g.blocks[d])} [{attrs}];")
    return "\n".join(lines + ["}"]) + "\n"


def _mermaid_escape(text):
    return text.replace('"', "#quot;").replace("<", "#lt;").replace(">", "#gt;")


def diagram_mermaid(loop):
    """Mermaid ``flowchart LR`` text of a loop: the nodes and edges of :func:`diagram_dot`.

    Nodes are ``n0``, ``n1``, … in ``syslist`` order, labelled with the block names; feedback edges
    are dotted (``-.->``) and red.

    Parameters
    ----------
    loop : control.InterconnectedSystem

    Examples
    --------
    >>> import mrcontrol as mr
    >>> print(diagram_mermaid(mr.build_loop()))           # doctest: +ELLIPSIS
    flowchart LR
    ...
        n0["traj<br/>out: p_d"]
    ...
        n6 -.->|"u_sat"| n5
        n6 -->|"u_sat→u"| n7
    ...
    """
    g = _graph(loop)
    lines = ["flowchart LR", f"    %% {_mermaid_escape(g.name or 'loop')}: drawn from its connect_map"]
    lines += [f'    n{v}["{"<br/>".join(map(_mermaid_escape, _node_text(g, v, chr(10)).split(chr(10))))}"]'
              for v in range(len(g.blocks))]
    feedback = []
    for k, ((s, d), labels) in enumerate(g.edges.items()):
        arrow = "-.->" if (s, d) in g.feedback else "-->"
        lines.append(f'    n{s} {arrow}|"{_mermaid_escape(", ".join(labels))}"| n{d}')
        if (s, d) in g.feedback:
            feedback.append(str(k))
    if feedback:
        lines.append(f"    linkStyle {','.join(feedback)} stroke:{_FEEDBACK},color:{_FEEDBACK}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------
# The matplotlib drawing

#: Inches per data unit of the drawing (a block is about 1.5 units wide).
_SCALE = 0.7
_LANE = 0.42


class _Layout(NamedTuple):
    graph: _Graph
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
    from .plotting import _literal
    return "\n".join(_literal(line) for line in str(text).split("\n"))


def _draw_box(ax, lay, v):
    from matplotlib.patches import FancyBboxPatch
    x, y = lay.xy(v)
    box = FancyBboxPatch((x - lay.w2, y - lay.h2), 2 * lay.w2, 2 * lay.h2, zorder=2, lw=1.2, fc=_BOX, ec=_INK,
                         boxstyle="round,pad=0,rounding_size=0.12")
    ax.add_patch(box)
    name, lines = lay.text[v]
    name_y = y + 0.1 * len(lines)
    ax.text(x, name_y, _shown(name), ha="center", va="center", fontsize=10, weight="bold", color=_INK, zorder=3)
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
    _arrow(ax, _INK, posA=(xa, ya), posB=(xb, yb), patchA=boxes[a], patchB=boxes[b])
    middle = ((xa + xb) / 2, (ya + yb) / 2 + (0.06 if ya == yb else 0.0))
    _label(ax, middle, text, _INK, boxed=ya != yb)
    return [middle]


def _self_loop(ax, lay, v, text):
    x, y = lay.xy(v)
    side = 1 if lay.free(v, 1) else -1
    y0, y1 = y + side * lay.h2, y + side * (lay.h2 + 0.4)
    _arrow(ax, _INK, [(x + 0.3, y0), (x + 0.3, y1), (x - 0.3, y1), (x - 0.3, y0)])
    ax.text(x, y1 + side * 0.05, _shown(text), fontsize=8, family="monospace", color=_INK, ha="center",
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
    for (v, side, role), items in ports.items():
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
        color = _FEEDBACK if edge in lay.graph.feedback else _INK
        _arrow(ax, color, verts)
        _label(ax, ((start[-1][0] + end[-1][0]) / 2, y), text, color, boxed=True)
        drawn += verts + [(start[-1][0], y + side * 0.2)]
    return drawn


def draw_diagram(loop, ax=None):
    """Draw a loop's block diagram with matplotlib alone (no Graphviz).

    The blocks are laid out in layers (longest paths of the graph without its feedback edges): a
    longest path runs along the middle row, blocks without inputs (sources, disturbances) sit above
    it, the others below. Arrows carry the signal names; feedback arrows (red) run in lanes below the
    blocks, and so do forward arrows that would cross a block on their way to or from a block below
    the middle row (the others run above). Each block lists the loop
    outputs it provides.

    Parameters
    ----------
    loop : control.InterconnectedSystem
    ax : matplotlib.axes.Axes, optional
        Where to draw. Default: a new figure (``matplotlib.figure.Figure``, no pyplot), sized to the
        drawing at 0.7 inch per block-width unit.

    Returns
    -------
    matplotlib.axes.Axes
        The axes drawn into; its ``figure`` holds the picture.

    Examples
    --------
    >>> import mrcontrol as mr
    >>> ax = draw_diagram(mr.build_loop())
    >>> sorted(t.get_text() for t in ax.texts if t.get_text() in ("ctrl", "plant", "sensor"))
    ['ctrl', 'plant', 'sensor']
    """
    g = _graph(loop)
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


# ---------------------------------------------------------------------------------------------------
# SVG and files

def _sha256(text):
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _svg_matplotlib(loop, digest):
    import matplotlib
    with matplotlib.rc_context({"svg.hashsalt": "mrcontrol.drawing", "svg.fonttype": "path"}):
        ax = draw_diagram(loop)
        buf = io.StringIO()
        ax.figure.savefig(buf, format="svg", metadata={
            "Date": None, "Title": f"block diagram of {loop.name}",
            "Description": f"drawn by mrcontrol.drawing from connect_map; DOT sha256 {digest}"})
    return buf.getvalue()


def _svg_graphviz(exe, dot):
    try:
        run = subprocess.run([exe, "-Tsvg"], input=dot.encode("utf-8"), capture_output=True, timeout=120)
    except (OSError, subprocess.SubprocessError) as exc:
        return None, str(exc)
    if run.returncode:
        return None, run.stderr.decode("utf-8", "replace").strip()
    return run.stdout.decode("utf-8"), ""


def _embed(svg, digest):
    comment = f"<!-- mrcontrol.drawing: DOT sha256 {digest} -->\n"
    head, sep, rest = svg.partition("?>\n")
    return head + sep + comment + rest if sep else comment + svg


def _check_engine(engine):
    if engine not in _ENGINES:
        raise ParameterError(f"engine = {engine!r}: must be one of {', '.join(map(repr, _ENGINES))}")


def diagram_svg(loop, engine="auto"):
    """SVG text of a loop's block diagram, with the SHA-256 of its :func:`diagram_dot` text embedded.

    Parameters
    ----------
    loop : control.InterconnectedSystem
    engine : {"auto", "dot", "matplotlib"}
        ``"dot"``: Graphviz's ``dot -Tsvg`` (must be on PATH); ``"matplotlib"``: :func:`draw_diagram`,
        written deterministically (no date, a fixed ``svg.hashsalt``); ``"auto"``: ``dot`` when
        ``shutil.which("dot")`` finds it (falling back to matplotlib if it fails), else matplotlib.

    Examples
    --------
    >>> import mrcontrol as mr
    >>> loop = mr.build_loop()
    >>> svg = diagram_svg(loop, engine="matplotlib")
    >>> embedded_dot_sha256(svg) == diagram(loop).sha256
    True
    """
    _check_engine(engine)
    _check(loop)
    dot = diagram_dot(loop)
    exe = None if engine == "matplotlib" else shutil.which("dot")
    if engine == "dot" and exe is None:
        raise ParameterError("engine = 'dot': the Graphviz program dot is not on PATH; install Graphviz "
                             "or use engine='matplotlib'")
    if exe is not None:
        svg, error = _svg_graphviz(exe, dot)
        if svg is not None:
            return _embed(svg, _sha256(dot))
        if engine == "dot":
            raise MrcontrolError(f"dot -Tsvg failed: {error}")
    return _svg_matplotlib(loop, _sha256(dot))


def embedded_dot_sha256(svg):
    """The SHA-256 of the DOT text that an SVG of :func:`diagram_svg` was drawn from, or None.

    Parameters
    ----------
    svg : str or path-like
        SVG text, or the path of an SVG file.

    Examples
    --------
    >>> embedded_dot_sha256("<svg><!-- no digest --></svg>") is None
    True
    """
    if isinstance(svg, os.PathLike) or (isinstance(svg, str) and "<" not in svg):
        with open(svg, encoding="utf-8") as fh:
            svg = fh.read()
    match = _DIGEST.search(svg)
    return match.group(1) if match else None


def diagram(loop, out=None, engine="auto"):
    """The block diagram of a loop: DOT and Mermaid text and the connection table; with ``out``, files.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        From :func:`~mrcontrol.diagram.build_loop` or :func:`control.interconnect`.
    out : str or path-like, optional
        A folder to write ``diagram.dot``, ``diagram.mmd`` and ``diagram.svg`` into (all three or,
        on an error, none; the folder is made if needed).
    engine : {"auto", "dot", "matplotlib"}
        How the SVG is drawn (:func:`diagram_svg`); only read when ``out`` is given.

    Returns
    -------
    Diagram
        ``dot``, ``mermaid``, ``sha256`` (of ``dot``, as embedded in the SVG), ``connections`` and
        ``files`` (the paths written).

    Examples
    --------
    >>> import mrcontrol as mr
    >>> d = diagram(mr.build_loop())
    >>> d.mermaid.splitlines()[0], len(d.sha256), d.files
    ('flowchart LR', 64, ())
    """
    _check_engine(engine)
    dot, mermaid = diagram_dot(loop), diagram_mermaid(loop)
    files = ()
    if out is not None:
        texts = {"diagram.dot": dot, "diagram.mmd": mermaid, "diagram.svg": diagram_svg(loop, engine)}
        with output_dir(out) as stage:
            for name, text in texts.items():
                write_text(os.path.join(stage, name), text)
        files = tuple(os.path.join(os.fspath(out), name) for name in texts)
    return Diagram(dot, mermaid, _sha256(dot), connections(loop), files)
