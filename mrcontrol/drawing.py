"""The block diagram of a loop, drawn from the live interconnection.

The drawing reads a loop only through :func:`~mrcontrol.wiring.connections` (the records of its
``connect_map``, ``input_map`` and ``output_map``; the connection model lives in :mod:`mrcontrol.wiring`,
whose names this module re-exports), so it draws any loop, the one :func:`~mrcontrol.closed_loop.build_loop`
builds or one a user wires with :func:`control.interconnect`.

* :func:`diagram_dot`, :func:`diagram_mermaid`: Graphviz and Mermaid text; one node per block, one edge
  per block pair that ``connect_map`` connects, labelled with its signals (``p[0], p[1]`` read ``p``).
* :func:`draw_diagram`: a layered picture drawn with matplotlib alone.
* :func:`diagram`: all of them; with ``out`` it writes ``diagram.dot``, ``diagram.mmd`` and
  ``diagram.svg``, the SVG carrying the SHA-256 of the DOT text (:func:`embedded_dot_sha256`), so a
  committed picture can be checked for being current without comparing pixels.

Feedback edges are the edges that a depth-first search (from the blocks the loop's inputs enter, then
from those nothing feeds) finds going back to a block on its path. Without them and the self-loops the
graph is acyclic, and its longest paths give the layers of the drawing. DOT draws them with
``constraint=false``, Mermaid dotted, matplotlib in red below the blocks. (The block graph and the
matplotlib layout are the private module ``mrcontrol._layout``.)
"""

from __future__ import annotations

import hashlib
import io
import os
import re
import shutil
import subprocess
from typing import TYPE_CHECKING, NamedTuple

from . import _layout
from ._io import output_dir, write_text
from ._layout import BOX, FEEDBACK, INK, graph, node_text
from .errors import MrcontrolError, ParameterError
from .wiring import (
    Connection,
    Connections,
    check_interconnection,
    connections,
    connections_text,
)

if TYPE_CHECKING:
    import control
    from matplotlib.axes import Axes

__all__ = ["Connection", "Connections", "Diagram", "connections", "connections_text", "diagram",
           "diagram_dot", "diagram_mermaid", "diagram_svg", "draw_diagram", "embedded_dot_sha256"]

_ENGINES = ("auto", "dot", "matplotlib")
_DIGEST = re.compile(r"DOT sha256 ([0-9a-f]{64})")


class Diagram(NamedTuple):
    """What :func:`diagram` returns: the texts, the DOT text's SHA-256 and the files written."""

    dot: str
    mermaid: str
    sha256: str                 #: hex SHA-256 of ``dot`` (UTF-8), as embedded in the SVG
    connections: Connections
    files: tuple = ()           #: paths written (``out`` given), else empty


# ---------------------------------------------------------------------------------------------------
# DOT and Mermaid

def _quote(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def diagram_dot(loop: control.InterconnectedSystem) -> str:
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
    g = graph(loop)
    lines = [f"digraph {_quote(g.name or 'loop')} {{",
             '    graph [rankdir=LR, nodesep=0.5, ranksep=0.8, fontname="Helvetica"];',
             f'    node [shape=box, style="rounded,filled", fillcolor="{BOX}", color="{INK}", '
             'fontname="Helvetica"];',
             f'    edge [color="{INK}", fontname="Courier", fontsize=10];']
    lines += [f"    {_quote(name)} [label={_quote(node_text(g, v, chr(10)))}];" for v, name in enumerate(g.blocks)]
    for (s, d), labels in g.edges.items():
        attrs = f"label={_quote(', '.join(labels))}"
        if (s, d) in g.feedback:
            attrs += f', constraint=false, color="{FEEDBACK}", fontcolor="{FEEDBACK}"'
        lines.append(f"    {_quote(g.blocks[s])} -> {_quote(g.blocks[d])} [{attrs}];")
    return "\n".join(lines + ["}"]) + "\n"


def _mermaid_escape(text):
    return text.replace('"', "#quot;").replace("<", "#lt;").replace(">", "#gt;")


def diagram_mermaid(loop: control.InterconnectedSystem) -> str:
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
    g = graph(loop)
    lines = ["flowchart LR", f"    %% {_mermaid_escape(g.name or 'loop')}: drawn from its connect_map"]
    lines += [f'    n{v}["{"<br/>".join(map(_mermaid_escape, node_text(g, v, chr(10)).split(chr(10))))}"]'
              for v in range(len(g.blocks))]
    feedback = []
    for k, ((s, d), labels) in enumerate(g.edges.items()):
        arrow = "-.->" if (s, d) in g.feedback else "-->"
        lines.append(f'    n{s} {arrow}|"{_mermaid_escape(", ".join(labels))}"| n{d}')
        if (s, d) in g.feedback:
            feedback.append(str(k))
    if feedback:
        lines.append(f"    linkStyle {','.join(feedback)} stroke:{FEEDBACK},color:{FEEDBACK}")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------
# The matplotlib drawing

def draw_diagram(loop: control.InterconnectedSystem, ax: Axes | None = None) -> Axes:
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
    return _layout.draw(graph(loop), ax)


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


def diagram_svg(loop: control.InterconnectedSystem, engine: str = "auto") -> str:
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
    check_interconnection(loop)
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


def embedded_dot_sha256(svg: str | os.PathLike[str]) -> str | None:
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


def diagram(loop: control.InterconnectedSystem, out: str | os.PathLike[str] | None = None,
            engine: str = "auto") -> Diagram:
    """The block diagram of a loop: DOT and Mermaid text and the connection table; with ``out``, files.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        From :func:`~mrcontrol.closed_loop.build_loop` or :func:`control.interconnect`.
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
    files: tuple[str, ...] = ()
    if out is not None:
        texts = {"diagram.dot": dot, "diagram.mmd": mermaid, "diagram.svg": diagram_svg(loop, engine)}
        with output_dir(out) as stage:
            for name, text in texts.items():
                write_text(os.path.join(stage, name), text)
        files = tuple(os.path.join(os.fspath(out), name) for name in texts)
    return Diagram(dot, mermaid, _sha256(dot), connections(loop), files)
