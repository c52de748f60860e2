"""mrcontrol.drawing: the diagram is read from the live interconnection (its connect_map), never from a copy.

For the default loop, the Kalman loop, the command-filter loop and a loop built here by hand with
``control.interconnect``, the expected block pairs are computed in this file straight from
``connect_map`` and the subsystems' signal counts, and the DOT and Mermaid texts are parsed here with
their own regular expressions. The committed ``docs/fig-3-1.svg`` must carry the SHA-256 of today's DOT
text of ``build_loop(Scenario())`` (run ``python docs/regenerate_diagram.py`` when it does not).
"""

import functools
import hashlib
import re
from pathlib import Path

import control as ct
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol import drawing
from mrcontrol.errors import ParameterError

DOCS = Path(__file__).resolve().parents[1] / "docs"
LOOP_NAMES = ["default", "kalman", "command", "hand"]

DOT_NODE = re.compile(r'^\s*"((?:[^"\\]|\\.)*)"\s*\[label=', re.M)
DOT_EDGE = re.compile(r'^\s*"((?:[^"\\]|\\.)*)"\s*->\s*"((?:[^"\\]|\\.)*)"\s*\[(.*)\];\s*$', re.M)
MERMAID_NODE = re.compile(r'^\s*(n\d+)\["([^"<]*)', re.M)
MERMAID_EDGE = re.compile(r'^\s*(n\d+)\s+(-->|-\.->)\|"([^"]*)"\|\s+(n\d+)\s*$', re.M)
SVG_DIGEST = re.compile(r"DOT sha256 ([0-9a-f]{64})")


def _hand_loop():
    """Three blocks of two signals each, wired by hand; F feeds C with gain -2, r enters at C."""
    plant = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs=["u[0]", "u[1]"],
                     outputs=["y[0]", "y[1]"], states=2, name="P")
    ctrl = ct.nlsys(None, lambda t, x, u, p: 5.0 * u, inputs=["e[0]", "e[1]"], outputs=["u[0]", "u[1]"],
                    name="C")
    filt = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs=["y[0]", "y[1]"],
                    outputs=["yf[0]", "yf[1]"], states=2, name="F")
    return ct.interconnect([plant, ctrl, filt], connections=[["P.u", "C.u"], ["F.y", "P.y"], ["C.e", ("F", "yf", -2)]],
                           inplist=["C.e"], inputs=["r[0]", "r[1]"], outlist=["P.y"], outputs=["y[0]", "y[1]"],
                           name="hand")


@functools.cache
def _loop(name):
    placement = {"default": "none", "kalman": "kalman", "command": "command"}
    if name == "hand":
        return _hand_loop()
    return mr.build_loop(mr.Scenario().updated({"filter.placement": placement[name]}))


def _expected_pairs(loop):
    """(source block, destination block) of every nonzero connect_map entry, from the signal counts."""
    owner_in = [s.name for s in loop.syslist for _ in range(s.ninputs)]
    owner_out = [s.name for s in loop.syslist for _ in range(s.noutputs)]
    return {(owner_out[k], owner_in[i]) for i, k in zip(*np.nonzero(loop.connect_map))}


def _dot_edges(text):
    return [(m[1], m[2], m[3]) for m in DOT_EDGE.finditer(text)]


def _mermaid_edges(text):
    ids = dict(MERMAID_NODE.findall(text))
    return [(ids[m[1]], ids[m[4]], m[2], m[3]) for m in MERMAID_EDGE.finditer(text)]


def _acyclic(pairs):
    pairs, nodes = set(pairs), {v for e in pairs for v in e}
    while nodes:
        sources = {v for v in nodes if not any(d == v and s in nodes for s, d in pairs)}
        if not sources:
            return False
        nodes -= sources
    return True


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_dot_edges_are_exactly_the_connected_block_pairs(name):
    loop = _loop(name)
    text = drawing.diagram_dot(loop)
    edges = [(s, d) for s, d, _ in _dot_edges(text)]
    assert len(edges) == len(set(edges)), "one edge per block pair"
    assert set(edges) == _expected_pairs(loop)
    assert DOT_NODE.findall(text) == [s.name for s in loop.syslist]
    assert text.startswith("digraph ") and text.rstrip().endswith("}")


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_mermaid_edges_are_the_same_pairs(name):
    loop = _loop(name)
    text = drawing.diagram_mermaid(loop)
    assert text.splitlines()[0] == "flowchart LR"
    assert [n for _, n in MERMAID_NODE.findall(text)] == [s.name for s in loop.syslist]
    edges = [(s, d) for s, d, _, _ in _mermaid_edges(text)]
    assert len(edges) == len(set(edges)) and set(edges) == _expected_pairs(loop)
    dot = {(s, d): ("constraint=false" in attrs) for s, d, attrs in _dot_edges(drawing.diagram_dot(loop))}
    assert {(s, d): arrow == "-.->" for s, d, arrow, _ in _mermaid_edges(text)} == dot


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_feedback_edges_break_every_cycle(name):
    # Without the edges drawn against the layered order (and self-loops) the block graph is acyclic.
    edges = _dot_edges(drawing.diagram_dot(_loop(name)))
    assert any("constraint=false" in attrs for _, _, attrs in edges)
    assert _acyclic([(s, d) for s, d, attrs in edges if s != d and "constraint=false" not in attrs])


@pytest.mark.parametrize("name, feedback", [
    ("default", {("sensor", "ctrl"), ("sat", "ctrl")}),
    ("kalman", {("kf", "ctrl"), ("sat", "ctrl")}),
    ("command", {("sensor", "ctrl"), ("sat", "ctrl"), ("ufilt", "ctrl")}),
    ("hand", {("F", "C")}),
])
def test_feedback_edges_of_the_loops(name, feedback):
    edges = _dot_edges(drawing.diagram_dot(_loop(name)))
    assert {(s, d) for s, d, attrs in edges if "constraint=false" in attrs} == feedback


@pytest.mark.parametrize("name, source, destination, label", [
    ("default", "traj", "ctrl", "p_d, v_d, a_d"),
    ("default", "ctrl", "ctrl", "u\u2192u_cmd"),
    ("default", "sat", "plant", "u_sat\u2192u"),
    ("kalman", "kf", "ctrl", "p_hat\u2192y, v_hat, a_hat"),
    ("command", "ufilt", "ctrl", "u_f\u2192u_cmd"),
    ("hand", "F", "C", "-2*yf\u2192e"),
    ("hand", "P", "F", "y"),
])
def test_edge_labels_name_the_signals_with_vectors_collapsed(name, source, destination, label):
    edges = {(s, d): attrs for s, d, attrs in _dot_edges(drawing.diagram_dot(_loop(name)))}
    assert re.match(r'label="([^"]*)"', edges[source, destination])[1] == label
    assert not any(re.search(r"\[\d+\]", attrs) for attrs in edges.values())


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_one_record_per_nonzero_connect_map_entry(name):
    loop = _loop(name)
    records = drawing.connections(loop)
    internal = [c for c in records if c.kind == "connection"]
    assert len(internal) == np.count_nonzero(loop.connect_map)
    assert len([c for c in records if c.kind == "input"]) == np.count_nonzero(loop.input_map)
    assert len([c for c in records if c.kind == "output"]) == np.count_nonzero(loop.output_map)
    assert sorted(c.gain for c in internal) == sorted(loop.connect_map[np.nonzero(loop.connect_map)])
    assert str(records) == drawing.connections_text(loop)


@pytest.mark.parametrize("name, destination, signal, source, gain", [
    ("default", "ctrl", "u_cmd[0]", "ctrl.u[0]", 1.0),
    ("default", "plant", "u[0]", "sat.u_sat[0]", 1.0),
    ("default", "sat", "u[0]", "ctrl.u[0]", 1.0),
    ("command", "ctrl", "u_cmd[0]", "ufilt.u_f[0]", 1.0),
    ("command", "sat", "u[0]", "ufilt.u_f[0]", 1.0),
    ("command", "plant", "u[0]", "sat.u_sat[0]", 1.0),
    ("kalman", "ctrl", "y[0]", "kf.p_hat[0]", 1.0),
    ("kalman", "ctrl", "u_cmd[0]", "ctrl.u[0]", 1.0),
    ("hand", "C", "e[1]", "F.yf[1]", -2.0),
    ("hand", "P", "u[0]", "C.u[0]", 1.0),
])
def test_who_feeds_each_input(name, destination, signal, source, gain):
    found = [(f"{c.source}.{c.source_signal}", c.gain) for c in drawing.connections(_loop(name))
             if c.kind == "connection" and (c.destination, c.destination_signal) == (destination, signal)]
    assert found == [(source, gain)]


@pytest.mark.parametrize("name, kind, expected", [
    ("default", "input", []),
    ("default", "output", [("plant", "p[0]", "p[0]"), ("plant", "v[0]", "v[0]"), ("traj", "p_d[0]", "p_d[0]"),
                           ("err", "e[0]", "e[0]"), ("ctrl", "u[0]", "u[0]"), ("sat", "u_sat[0]", "u_sat[0]"),
                           ("sensor", "y[0]", "y[0]")]),
    ("hand", "input", [("C", "e[0]", "r[0]"), ("C", "e[1]", "r[1]")]),
    ("hand", "output", [("P", "y[0]", "y[0]"), ("P", "y[1]", "y[1]")]),
])
def test_external_inputs_and_outputs(name, kind, expected):
    records = [c for c in drawing.connections(_loop(name)) if c.kind == kind]
    if kind == "input":
        assert [(c.destination, c.destination_signal, c.source_signal) for c in records] == expected
        assert all(c.source is None for c in records)
    else:
        assert [(c.source, c.source_signal, c.destination_signal) for c in records] == expected
        assert all(c.destination is None for c in records)


def test_connections_text_reads_the_maps():
    text = drawing.connections_text(_loop("default"))
    assert re.search(r"^\s+ctrl\.u\[0\]\s+-> ctrl\.u_cmd\[0\]$", text, re.M)
    assert re.search(r"^\s+sat\.u_sat\[0\]\s+-> plant\.u\[0\]$", text, re.M)
    assert "(gain -2)" in drawing.connections_text(_loop("hand"))


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_diagram_writes_the_three_files(name, tmp_path):
    loop = _loop(name)
    result = drawing.diagram(loop, out=tmp_path / "fig")
    files = {p.name: p for p in (tmp_path / "fig").iterdir()}
    assert sorted(files) == ["diagram.dot", "diagram.mmd", "diagram.svg"]
    assert sorted(Path(f).name for f in result.files) == sorted(files)
    assert files["diagram.dot"].read_text(encoding="utf-8") == result.dot == drawing.diagram_dot(loop)
    assert files["diagram.mmd"].read_text(encoding="utf-8") == result.mermaid == drawing.diagram_mermaid(loop)
    svg = files["diagram.svg"].read_text(encoding="utf-8")
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    assert SVG_DIGEST.search(svg)[1] == hashlib.sha256(result.dot.encode("utf-8")).hexdigest() == result.sha256


def test_diagram_without_out_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = drawing.diagram(_loop("hand"))
    assert result.files == () and list(tmp_path.iterdir()) == []
    assert result.sha256 == hashlib.sha256(result.dot.encode("utf-8")).hexdigest()


def test_svg_is_deterministic_without_a_date():
    loop = _loop("default")
    first = drawing.diagram_svg(loop, engine="matplotlib")
    assert first == drawing.diagram_svg(loop, engine="matplotlib")
    assert "<dc:date>" not in first
    assert drawing.embedded_dot_sha256(first) == hashlib.sha256(drawing.diagram_dot(loop).encode()).hexdigest()


def test_committed_figure_is_current():
    loop = mr.build_loop(mr.Scenario())
    svg = (DOCS / "fig-3-1.svg").read_text(encoding="utf-8")
    digest = hashlib.sha256(drawing.diagram_dot(loop).encode("utf-8")).hexdigest()
    assert SVG_DIGEST.search(svg) and SVG_DIGEST.search(svg)[1] == digest, \
        "docs/fig-3-1.svg is out of date: run python docs/regenerate_diagram.py"
    assert drawing.embedded_dot_sha256(DOCS / "fig-3-1.svg") == digest
    assert (DOCS / "fig-3-1.mmd").read_text(encoding="utf-8") == drawing.diagram_mermaid(loop), \
        "docs/fig-3-1.mmd is out of date: run python docs/regenerate_diagram.py"


def _overlap(a, b):
    return (a.get_x() < b.get_x() + b.get_width() and b.get_x() < a.get_x() + a.get_width()
            and a.get_y() < b.get_y() + b.get_height() and b.get_y() < a.get_y() + a.get_height())


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_drawing_has_one_box_per_block_and_no_overlaps(name):
    from matplotlib.patches import FancyBboxPatch
    loop = _loop(name)
    ax = drawing.draw_diagram(loop)
    boxes = [p for p in ax.patches if isinstance(p, FancyBboxPatch)]
    assert len(boxes) == len(loop.syslist)
    assert not any(_overlap(a, b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    texts = {t.get_text() for t in ax.texts}
    assert {s.name for s in loop.syslist} <= texts
    labels = [re.match(r'label="([^"]*)"', attrs)[1] for _, _, attrs in _dot_edges(drawing.diagram_dot(loop))]
    drawn = " ".join(texts).replace("\n", " ")
    assert all(part in drawn for label in labels for part in label.split(", "))


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_drawing_is_readable(name):
    from figcheck import assert_readable
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    fig = drawing.draw_diagram(_loop(name)).figure
    FigureCanvasAgg(fig)                    # a bare Figure: give it a canvas that renders
    assert_readable(fig)


def test_draw_diagram_into_given_axes():
    from matplotlib.figure import Figure
    ax = Figure().add_subplot()
    assert drawing.draw_diagram(_loop("hand"), ax=ax) is ax


@pytest.mark.parametrize("bad", [None, "loop", mr.Scenario(), ct.ss(-1, 1, 1, 0)],
                         ids=["None", "str", "Scenario", "StateSpace"])
@pytest.mark.parametrize("fn", [drawing.connections, drawing.connections_text, drawing.diagram_dot,
                                drawing.diagram_mermaid, drawing.draw_diagram, drawing.diagram,
                                drawing.diagram_svg])
def test_not_an_interconnected_system(fn, bad):
    with pytest.raises(ParameterError, match=r"^loop = \w+: expected a control\.InterconnectedSystem; "):
        fn(bad)


def test_scenario_gets_the_fix_named():
    with pytest.raises(ParameterError, match=r"mrcontrol\.build_loop\(scenario\)"):
        drawing.diagram_dot(mr.Scenario())


@pytest.mark.parametrize("fn", [drawing.diagram, drawing.diagram_svg])
def test_bad_engine(fn):
    with pytest.raises(ParameterError, match=r"^engine = 'png': must be one of 'auto', 'dot', 'matplotlib'"):
        fn(_loop("hand"), engine="png")


def test_dot_engine_without_graphviz(monkeypatch):
    monkeypatch.setattr(drawing.shutil, "which", lambda name: None)
    with pytest.raises(ParameterError, match=r"engine = 'dot': the Graphviz program dot is not on PATH"):
        drawing.diagram_svg(_loop("hand"), engine="dot")
    assert drawing.embedded_dot_sha256(drawing.diagram_svg(_loop("hand"))) is not None     # auto: matplotlib


def test_quotes_in_block_names_are_escaped():
    a = ct.nlsys(None, lambda t, x, u, p: u, inputs=["u"], outputs=["y"], name='say "hi"')
    b = ct.nlsys(None, lambda t, x, u, p: u, inputs=["y"], outputs=["z"], name="b<1>")
    loop = ct.interconnect([a, b], connections=[[("b<1>", "y"), ('say "hi"', "y")]], inplist=[('say "hi"', "u")],
                           outlist=[("b<1>", "z")])
    dot, mermaid = drawing.diagram_dot(loop), drawing.diagram_mermaid(loop)
    assert [(s, d) for s, d, _ in _dot_edges(dot)] == [('say \\"hi\\"', "b<1>")]
    assert "say #quot;hi#quot;" in mermaid and "b#lt;1#gt;" in mermaid and 'say "hi"' not in mermaid


def _fake_dot(tmp_path, script):
    exe = tmp_path / "dot"
    exe.write_text("#!/bin/sh\ncat >/dev/null\n" + script)
    exe.chmod(0o755)
    return str(exe)


def test_dot_program_used_when_on_path(tmp_path, monkeypatch):
    exe = _fake_dot(tmp_path, "printf '<?xml version=\"1.0\"?>\\n<svg xmlns=\"http://www.w3.org/2000/svg\"/>\\n'\n")
    monkeypatch.setattr(drawing.shutil, "which", lambda name: exe if name == "dot" else None)
    loop = _loop("hand")
    svg = drawing.diagram_svg(loop)
    assert svg.splitlines()[0] == '<?xml version="1.0"?>' and svg.rstrip().endswith("/>")
    assert SVG_DIGEST.search(svg)[1] == hashlib.sha256(drawing.diagram_dot(loop).encode()).hexdigest()


def test_failing_dot_program(tmp_path, monkeypatch):
    exe = _fake_dot(tmp_path, "echo 'syntax error' >&2\nexit 1\n")
    monkeypatch.setattr(drawing.shutil, "which", lambda name: exe)
    assert "<dc:description>" in drawing.diagram_svg(_loop("hand"))            # auto: falls back to matplotlib
    with pytest.raises(mr.MrcontrolError, match="dot -Tsvg failed: syntax error"):
        drawing.diagram_svg(_loop("hand"), engine="dot")


@pytest.mark.parametrize("block, signal", [
    ("blk$\\frac$", "y$\\frac$"),          # before: a mathtext ParseSyntaxException when drawn
    ("g$x^2$", "a$b$"),                    # before: an italic x² and b
    ("two\nlines$", "s_1^2"),
])
def test_user_names_are_drawn_as_written(block, signal):
    import matplotlib
    matplotlib.use("Agg")
    a = ct.nlsys(None, lambda t, x, u, p: u, inputs=["u"], outputs=[signal], name=block, dt=True)
    b = ct.nlsys(None, lambda t, x, u, p: -u, inputs=[signal], outputs=["u"], name="gain", dt=True)
    ax = mr.draw_diagram(ct.interconnect([a, b], inputs=[], outputs=[]))
    ax.figure.canvas.draw()                                 # mathtext is parsed here
    texts = [t for t in ax.texts if t.get_text()]
    shown = {t.get_text().replace("\\$", "$") for t in texts}
    assert block in shown and signal in shown, shown
    assert not any(t._preprocess_math(t.get_text())[1] for t in texts)   # no text is drawn as mathtext
    import matplotlib.pyplot as plt
    plt.close(ax.figure)
