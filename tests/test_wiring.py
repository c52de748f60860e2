"""mrcontrol.wiring: the connection model read from a loop's maps, and the names drawing keeps for it.

The expected block names and map shapes are written out here from the subsystems' names and signal
counts, never from wiring itself.
"""

import control as ct
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol import drawing, wiring
from mrcontrol.errors import ParameterError


def _gain(name, k=2.0):
    return ct.nlsys(None, lambda t, x, u, p: k * u, inputs=["u[0]"], outputs=["y[0]"], name=name)


def _chain(*names):
    """Static gains in a chain, each block's y feeding the next one's u (by position, not by name)."""
    blocks = [_gain(n) for n in names]
    loop = ct.interconnect(blocks, connections=[[(i + 1, "u[0]"), (i, "y[0]")] for i in range(len(blocks) - 1)],
                           inplist=[(0, "u[0]")], inputs=["r[0]"], outlist=[(len(blocks) - 1, "y[0]")],
                           outputs=["z[0]"], name="chain", warn_duplicate=False)
    return loop


@pytest.mark.parametrize("names, expected", [
    (("a", "b", "c"), ["a", "b", "c"]),
    (("g", "g", "g"), ["g", "g_1", "g_2"]),
    (("g", "h", "g"), ["g", "h", "g_1"]),
])
def test_block_names_are_unique_in_syslist_order(names, expected):
    assert wiring.block_names(_chain(*names)) == expected


def test_connection_ends_are_block_names():
    loop = _chain("g", "h", "g")
    records = wiring.connections(loop)
    assert records.blocks == ("g", "h", "g_1")
    assert [(c.source, c.source_signal, c.destination, c.destination_signal, c.kind) for c in records] == [
        (None, "r[0]", "g", "u[0]", "input"),
        ("g", "y[0]", "h", "u[0]", "connection"),
        ("h", "y[0]", "g_1", "u[0]", "connection"),
        ("g_1", "y[0]", None, "z[0]", "output"),
    ]


def test_check_interconnection_accepts_the_thesis_loop():
    assert wiring.check_interconnection(mr.build_loop()) is None


@pytest.mark.parametrize("bad, match", [
    (None, r"^loop = NoneType: expected a control\.InterconnectedSystem; build one with mrcontrol\.build_loop"),
    (mr.Scenario(), r"^loop = Scenario: expected a control\.InterconnectedSystem; pass mrcontrol\.build_loop"),
    (ct.ss(-1, 1, 1, 0), r"^loop = StateSpace: expected a control\.InterconnectedSystem"),
])
def test_check_interconnection_refuses_what_is_not_a_loop(bad, match):
    with pytest.raises(ParameterError, match=match):
        wiring.check_interconnection(bad)


@pytest.mark.parametrize("what, shape, match", [
    ("connect_map", (3, 2), r"^loop\.connect_map: shape \(3, 2\) does not match the signals of loop\.syslist \(2 inp"),
    ("input_map", (1, 1), r"^loop\.input_map: shape \(1, 1\) does not match .*\(2 inputs, 2 outputs\)"),
    ("output_map", (1, 3), r"^loop\.output_map: shape \(1, 3\) does not match .*\(2 inputs, 2 outputs\)"),
])
def test_check_interconnection_refuses_maps_that_do_not_fit(what, shape, match):
    loop = _chain("a", "b")
    setattr(loop, what, np.zeros(shape))
    with pytest.raises(ParameterError, match=match):
        wiring.check_interconnection(loop)


@pytest.mark.parametrize("name", ["Connection", "Connections", "connections", "connections_text"])
def test_drawing_re_exports_the_connection_model(name):
    assert getattr(drawing, name) is getattr(wiring, name)


