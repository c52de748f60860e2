"""mrcontrol.compose: replacing and inserting blocks keeps every other wire of the loop.

The reference loops are built here or by :func:`mrcontrol.build_loop`; the expected maps and
simulated outputs come from building the wanted loop directly (``build_loop`` of the changed scenario,
or ``control.interconnect`` by hand), never from compose itself.
"""

import functools
import warnings

import control as ct
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.blocks.controller import controller_block
from mrcontrol.compose import insert_block, replace_block
from mrcontrol.errors import ParameterError

SHORT = {"simulation.duration": 0.2}
LOOPS = {"default": {}, "kalman": {"filter.placement": "kalman"}, "command": {"filter.placement": "command"}}


@functools.lru_cache(maxsize=None)
def _loop(kind):
    scenario = mr.Scenario().updated({**SHORT, **LOOPS[kind]})
    return scenario, mr.build_loop(scenario)


def _maps(loop):
    return {"connect_map": loop.connect_map, "input_map": loop.input_map, "output_map": loop.output_map}


def _same_loop(new, old):
    for what, matrix in _maps(old).items():
        np.testing.assert_array_equal(getattr(new, what), matrix, err_msg=what)
    assert new.output_labels == old.output_labels
    assert new.input_labels == old.input_labels
    assert new.state_labels == old.state_labels
    assert (new.dt, new.name) == (old.dt, old.name)


def _p0(scenario, loop):
    T = scenario.simulation.times
    resp = ct.input_output_response(loop, T, 0, mr.initial_state(scenario, loop))
    return resp.outputs[loop.output_labels.index("p[0]")]


def _gain_block(gain, name="coil"):
    return ct.NonlinearIOSystem(None, lambda t, x, u, params: gain * u, inputs=["u[0]"], outputs=["u_c[0]"],
                                name=name, dt=None)


def _hand_loop():
    """P (2 states) and C (static): C reads r (a loop input) and -P.y; P reads C.u; outputs y and -u."""
    plant = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs=["u[0]"], outputs=["y[0]"],
                     states=["x[0]"], name="P", params={"tau": 1.0})
    ctrl = ct.nlsys(None, lambda t, x, u, p: 3.0 * (u[0] + u[1]), inputs=["r[0]", "e[0]"], outputs=["u[0]"],
                    name="C", params={"kp": 3.0})
    return ct.interconnect([plant, ctrl], connections=[["P.u[0]", "C.u[0]"], ["C.e[0]", "-P.y[0]"]],
                           inplist=["C.r[0]"], inputs=["ref"], outlist=["P.y[0]", ("C", "u[0]", -2.0)],
                           outputs=["y", "minus_2u"], name="hand")


# ---------------------------------------------------------------------------------------------------
# replace_block

@pytest.mark.parametrize("kind, index", [(k, i) for k in LOOPS for i in range(len(_loop(k)[1].syslist))])
def test_replacing_a_block_by_itself_rebuilds_the_loop(kind, index):
    _, loop = _loop(kind)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = replace_block(loop, loop.syslist[index])
    _same_loop(new, loop)
    assert [s.name for s in new.syslist] == [s.name for s in loop.syslist]


def test_hand_built_loop_with_negative_gains_is_rebuilt():
    loop = _hand_loop()
    assert loop.connect_map[2, 0] == -1.0 and loop.output_map[1, 1] == -2.0     # the gains are there
    for block in loop.syslist:
        new = replace_block(loop, block)
        _same_loop(new, loop)
        assert new.params == {"tau": 1.0, "kp": 3.0}
    x = np.array([0.5])
    np.testing.assert_array_equal(new.output(0, x, [0.2]), loop.output(0, x, [0.2]))
    np.testing.assert_allclose(new.output(0, x, [0.2]), [0.5, -2 * 3.0 * (0.2 - 0.5)])


def test_input_gain_and_probe_are_kept():
    """An input_map gain (set by hand; interconnect allows none) and a loop output reading a block input."""
    loop = _hand_loop()
    probe = ct.interconnect(loop.syslist, connections=[["P.u[0]", "C.u[0]"], ["C.e[0]", "-P.y[0]"]],
                            inplist=["C.r[0]"], inputs=["ref"], outlist=["P.u[0]"], outputs=["u_in"],
                            name="probe")
    probe.input_map[probe.input_offset[1], 0] = 0.5
    new = replace_block(probe, probe.syslist[1])
    _same_loop(new, probe)
    assert new.output(0, [1.0], [2.0])[0] == pytest.approx(3.0 * (0.5 * 2.0 - 1.0))


def test_output_reading_a_label_that_is_both_input_and_output():
    """B has input x[0] and output x[0]; output a reads both, b only the input (maps set by hand)."""
    src = ct.nlsys(None, lambda t, x, u, p: [2.0], inputs=[], outputs=["x[0]"], name="S", dt=None)
    twice = ct.nlsys(None, lambda t, x, u, p: 3.0 * u, inputs=["x[0]"], outputs=["x[0]"], name="B", dt=None)
    loop = ct.interconnect([src, twice], connections=[["B.x[0]", "S.x[0]"]], inplist=[], outlist=["B.x[0]"] * 2,
                           outputs=["a", "b"], name="same")
    n_out = 2                                                    # S.x[0], B.x[0]; then the inputs: B.x[0]
    loop.output_map[:] = 0.0
    loop.output_map[0, [1, n_out]] = [1.0, 1.0]
    loop.output_map[1, n_out] = -1.0
    new = replace_block(loop, twice)
    _same_loop(new, loop)
    np.testing.assert_array_equal(new.output(0, [], []), [6.0 + 2.0, -2.0])


def test_replaced_controller_equals_the_loop_built_with_its_gain():
    scenario, loop = _loop("default")
    slow = controller_block(mr.Controller(Gbar=0.0006), 1, 0.002)
    new = replace_block(loop, slow)
    assert new.syslist[5] is slow and new.state_labels == loop.state_labels
    reference = mr.build_loop(scenario.updated({"controller.Gbar": 0.0006}))
    p_new, p_ref, p_old = _p0(scenario, new), _p0(scenario, reference), _p0(scenario, loop)
    np.testing.assert_allclose(p_new, p_ref, rtol=0, atol=1e-12)
    assert np.max(np.abs(p_new - p_old)) > 1e-6                  # the gain does change the response


def test_replacement_under_another_name_keeps_the_wiring():
    _, loop = _loop("default")
    sat = mr.saturation_block(mr.Actuator(), 1).copy(name="limiter")
    new = replace_block(loop, sat, name="sat")
    before = [str(c).replace("sat.", "limiter.") for c in mr.connections(loop)]
    assert [str(c) for c in mr.connections(new)] == before
    assert new.syslist[6] is sat


def test_params_of_the_old_block_do_not_linger():
    loop = _hand_loop()
    ctrl = ct.nlsys(None, lambda t, x, u, p: 3.0 * (u[0] + u[1]), inputs=["r[0]", "e[0]"], outputs=["u[0]"],
                    name="C", params={"ki": 1.0})
    new = replace_block(loop, ctrl)
    assert new.params == {"tau": 1.0, "ki": 1.0}
    assert replace_block(loop, ctrl.copy(name="C")).params == {"tau": 1.0, "ki": 1.0}


def test_new_params_win_over_the_old_blocks():
    """The loop's params override its subsystems' at run time, so stale keys would silently win."""
    def ctrl(kp):
        return ct.nlsys(None, lambda t, x, u, p: p["kp"] * (u[0] + u[1]), inputs=["r[0]", "e[0]"],
                        outputs=["u[0]"], name="C", params={"kp": kp}, dt=None)
    plant = _hand_loop().syslist[0]
    loop = ct.interconnect([plant, ctrl(3.0)], connections=[["P.u[0]", "C.u[0]"], ["C.e[0]", "-P.y[0]"]],
                           inplist=["C.r[0]"], inputs=["ref"], outlist=["C.u[0]"], outputs=["u"], name="kp")
    new = replace_block(loop, ctrl(7.0))
    assert (loop.params, new.params) == ({"tau": 1.0, "kp": 3.0}, {"tau": 1.0, "kp": 7.0})
    assert (loop.output(0, [0.5], [1.5])[0], new.output(0, [0.5], [1.5])[0]) == (3.0, 7.0)


def test_loop_params_are_the_union_of_the_new_blocks():
    _, loop = _loop("default")
    plain = ct.nlsys(None, lambda t, x, u, p: np.clip(u, -0.1, 0.1), inputs=["u[0]"], outputs=["u_sat[0]"],
                     name="sat", dt=None)
    new = replace_block(loop, plain)
    expected = {}
    for block in new.syslist:
        expected |= block.params
    assert new.params == expected and "actuator.u_max" not in new.params
    assert all(key in expected for key in set(loop.params) - set(loop.syslist[6].params))


# ---------------------------------------------------------------------------------------------------
# insert_block

@pytest.mark.parametrize("kind", list(LOOPS))
def test_unit_gain_block_leaves_the_response_unchanged(kind):
    scenario, loop = _loop(kind)
    new = insert_block(loop, _gain_block(1.0), "sat.u_sat", "plant.u")
    lines = [str(c) for c in mr.connections(new)]
    for wire in ("sat.u_sat[0] -> coil.u[0]", "coil.u_c[0] -> plant.u[0]", "sat.u_sat[0] -> ctrl.u_sat[0]"):
        assert wire in lines
    assert "sat.u_sat[0] -> plant.u[0]" not in lines
    names = [s.name for s in new.syslist]
    assert names[names.index("sat") + 1] == "coil" and new.state_labels == loop.state_labels
    np.testing.assert_allclose(_p0(scenario, new), _p0(scenario, loop), rtol=0, atol=1e-12)


def test_gain_two_block_changes_the_response():
    scenario, loop = _loop("default")
    base = _p0(scenario, loop)
    doubled = _p0(scenario, insert_block(loop, _gain_block(2.0), "sat.u_sat[0]", ["plant.u"]))
    assert np.max(np.abs(doubled - base)) > 1e-6


def test_inserted_block_keeps_the_gain_of_the_wire():
    loop = _hand_loop()
    neg = ct.nlsys(None, lambda t, x, u, p: u, inputs=["a[0]", "b[0]"], outputs=["c[0]"], name="F")
    with warnings.catch_warnings():
        warnings.simplefilter("error")                         # F.b is left unconnected: no warning
        new = insert_block(loop, neg, "P.y", "C.e", input="a")
    expected = ct.interconnect(
        [loop.syslist[0], neg, loop.syslist[1]],
        connections=[["P.u[0]", "C.u[0]"], ["F.a[0]", "P.y[0]"], ["C.e[0]", "-F.c[0]"]],
        inplist=["C.r[0]"], inputs=["ref"], outlist=["P.y[0]", ("C", "u[0]", -2.0)],
        outputs=["y", "minus_2u"], name="hand", check_unused=False)
    _same_loop(new, expected)


def _vector_loop():
    """P and C with two signals each: P.u reads C.u, C.e reads -P.y, r enters at C.r; outputs y."""
    plant = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs=["u[0]", "u[1]"],
                     outputs=["y[0]", "y[1]"], states=2, name="P")
    ctrl = ct.nlsys(None, lambda t, x, u, p: 5.0 * (u[:2] + u[2:]), inputs=["r[0]", "r[1]", "e[0]", "e[1]"],
                    outputs=["u[0]", "u[1]"], name="C")
    return ct.interconnect([plant, ctrl], connections=[["P.u", "C.u"], ["C.e", "-P.y"]], inplist=["C.r"],
                           inputs=["r[0]", "r[1]"], outlist=["P.y"], outputs=["y[0]", "y[1]"], name="vec")


@pytest.mark.parametrize("source, sink, wires", [
    ("C.u[1]", "P.u[1]", ["C.u[0] -> P.u[0]", "C.u[1] -> G.a[0]", "G.b[0] -> P.u[1]"]),
    ("C.u[0]", ["P.u[0]"], ["C.u[0] -> G.a[0]", "G.b[0] -> P.u[0]", "C.u[1] -> P.u[1]"]),
    ("P.y[0]", "C.e[0]", ["P.y[0] -> G.a[0]", "G.b[0] -> C.e[0]  (gain -1)", "P.y[1] -> C.e[1]  (gain -1)"]),
])
def test_insert_on_one_signal_of_a_vector(source, sink, wires):
    gain = ct.nlsys(None, lambda t, x, u, p: 4.0 * u, inputs=["a[0]"], outputs=["b[0]"], name="G", dt=None)
    new = insert_block(_vector_loop(), gain, source, sink)
    lines = [str(c) for c in mr.connections(new)]
    assert all(w in lines for w in wires), lines
    assert [s.name for s in new.syslist] == (["P", "G", "C"] if source.startswith("P") else ["P", "C", "G"])
    assert len([c for c in mr.connections(new) if c.kind == "connection"]) == 5


def test_linear_loop_stays_linear_with_its_gains():
    """All blocks StateSpace: interconnect returns a LinearICSystem, whose A, B, C, D must follow the maps."""
    P = ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["u[0]"], outputs=["y[0]"], name="P")
    C = ct.ss([], [], [], [[2.0, 1.0]], inputs=["r[0]", "e[0]"], outputs=["u[0]"], name="C")
    loop = ct.interconnect([P, C], connections=[["P.u[0]", "C.u[0]"], ["C.e[0]", "-P.y[0]"]], inplist=["C.r[0]"],
                           inputs=["ref"], outlist=["P.y[0]", "C.e[0]"], outputs=["y", "e_in"], name="lin")
    loop.input_map[1, 0] = 0.5                                  # r enters at half gain
    new = replace_block(loop, C)
    _same_loop(new, loop)
    assert isinstance(new, ct.LinearICSystem)
    np.testing.assert_array_equal([new.A, new.B], [[[-2.0]], [[1.0]]])       # 2 * 0.5 = 1
    np.testing.assert_array_equal(new.C, [[1.0], [-1.0]])                    # e_in reads C.e = -y
    G = ct.ss([], [], [], [[3.0]], inputs=["a[0]"], outputs=["b[0]"], name="G")
    three = insert_block(loop, G, "P.y", "C.e")
    np.testing.assert_array_equal(three.A, [[-4.0]])                        # loop gain 2 * 3
    np.testing.assert_array_equal(three.C, [[1.0], [-3.0]])                  # C.e now reads -3 y


# ---------------------------------------------------------------------------------------------------
# errors

def _two_in(name="coil"):
    return ct.nlsys(None, lambda t, x, u, p: u[:1], inputs=["a[0]", "b[0]"], outputs=["c[0]"], name=name, dt=None)


def _two_out(name="coil"):
    return ct.nlsys(None, lambda t, x, u, p: np.concatenate([u, 3.0 * u]), inputs=["u[0]"],
                    outputs=["c[0]", "d[0]"], name=name, dt=None)


@pytest.mark.parametrize("args, kwargs, match", [
    (("ctrl", _gain_block(1.0, "sat"), "sat.u_sat", "plant.u"), {}, r"loop = str: expected"),
    ((None, "coil", "sat.u_sat", "plant.u"), {}, r"^block = str: expected a control\.InputOutputSystem \(a "
                                                 r"control\.NonlinearIOSystem, say, made with control\.nlsys\)$"),
    ((None, _gain_block(1.0, "sat"), "sat.u_sat", "plant.u"), {},
     r"^block\.name = 'sat': the loop already has a block of that name; rename it \(e\.g\. "
     r"block\.copy\(name=\.\.\.\)\) to one not in traj, flow, dist, noise, sensor, ctrl, sat, plant, err$"),
    ((None, _gain_block(1.0), "sat.u_sat", "sensor.p"), {},
     r"^sink = sensor\.p\[0\]: it does not read sat\.u_sat\[0\] in the loop 'loop' \(it reads plant\.p\[0\]\); "
     r"insert the block on a wire the loop has \(see mrcontrol\.connections\)$"),
    ((None, _gain_block(1.0), "ctrl.u", "plant.u"), {}, r"sink = plant\.u\[0\]: it does not read ctrl\.u\[0\]"),
    ((None, _gain_block(1.0), "sat.nope", "plant.u"), {}, r"source = 'sat\.nope': block 'sat' \(outputs\) has no"),
    ((None, _gain_block(1.0), "satu", "plant.u"), {}, r"source = 'satu': expected 'block\.signal'"),
    ((None, _gain_block(1.0), "sat.", "plant.u"), {},
     r"^source = 'sat\.': expected 'block\.signal', e\.g\. 'sat\.u_sat' or 'plant\.u\[0\]'$"),
    ((None, _gain_block(1.0), ".u_sat", "plant.u"), {}, r"^source = '\.u_sat': expected 'block\.signal'"),
    ((None, _gain_block(1.0), "sat.u_sat", "plant."), {}, r"^sink = 'plant\.': expected 'block\.signal'"),
    ((None, _gain_block(1.0), "motor.u", "plant.u"), {}, r"source block = 'motor': .*blocks are traj, flow"),
    ((None, _gain_block(1.0), "sat.u_sat", "pump.u"), {}, r"sink block = 'pump'"),
    ((None, _gain_block(1.0), "sat.u_sat", "plant.w"), {},
     r"^sink = 'plant\.w': block 'plant' has no such signal; it has u, v_f, d \(u\[0\], v_f\[0\], d\[0\]\)$"),
    ((None, _gain_block(1.0), "sat.u_sat", "traj.u"), {},                       # traj has no inputs
     r"^sink = 'traj\.u': block 'traj' has no such signal; it has none \(no labels\)$"),
    ((None, _two_in(), "sat.u_sat", "plant.u"), {},
     r"input = None: block 'coil' has the inputs a, b; name the one to use, e\.g\. input='a'"),
    ((None, _two_in(), "sat.u_sat", "plant.u"), {"input": "z"}, r"input = 'z': block 'coil' has no"),
    ((None, ct.nlsys(None, lambda t, x, u, p: u, inputs=["u[0]"], outputs=["c[0]", "c[1]"], name="coil", dt=None),
      "sat.u_sat", "plant.u"), {}, r"output = 'c': block 'coil' has 2 .* has 1; the widths must agree"),
    ((None, ct.nlsys(None, lambda t, x, u, p: u[:1], inputs=["u[0]", "u[1]"], outputs=["c[0]"], name="coil",
                     dt=None), "sat.u_sat", "plant.u"), {},
     r"^input = 'u': block 'coil' has 2 such signal\(s\), the source 'sat\.u_sat' has 1; the widths must agree$"),
    ((None, _two_out(), "sat.u_sat", "plant.u"), {},
     r"^output = None: block 'coil' has the outputs c, d; name the one to use, e\.g\. output='c'$"),
    ((None, _two_out(), "sat.u_sat", "plant.u"), {"output": "z"},
     r"^output = 'z': block 'coil' has no such signal; it has c, d \(c\[0\], d\[0\]\)$"),
    ((None, _gain_block(1.0), "sat.u_sat", []), {},
     r"^sink = \[\]: name at least one input that reads 'sat\.u_sat', as 'plant\.u' or a list of such strings$"),
    ((None, _gain_block(1.0), "sat.u_sat", 7), {}, r"sink = 7: name at least one input"),
    ((None, _gain_block(1.0), "sat.u_sat", ["plant.u", 7]), {}, r"sink = 7: expected 'block\.signal'"),
    ((None, ct.nlsys(None, lambda t, x, u, p: [1.0], inputs=[], outputs=["c[0]"], name="coil", dt=None),
      "sat.u_sat", "plant.u"), {}, r"block 'coil': has no inputs"),
    ((None, _gain_block(1.0).copy(name="coil"), "sat.u_sat", "plant.u"), {}, None),
])
def test_insert_block_errors(args, kwargs, match):
    loop = _loop("default")[1] if args[0] is None else args[0]
    if match is None:                                              # a control row: this one is fine
        assert insert_block(loop, *args[1:], **kwargs).syslist[7].name == "coil"
        return
    with pytest.raises(ParameterError, match=match):
        insert_block(loop, *args[1:], **kwargs)


def test_insert_block_timebase_error():
    fast = ct.nlsys(lambda t, x, u, p: x, lambda t, x, u, p: u, inputs=["u[0]"], outputs=["u_c[0]"], states=1,
                    name="coil", dt=0.001)
    with pytest.raises(ParameterError, match=r"block 'coil': dt = 0\.001 cannot join .* dt = 0\.002"):
        insert_block(_loop("default")[1], fast, "sat.u_sat", "plant.u")


@pytest.mark.parametrize("block, name, match", [
    (ct.nlsys(None, lambda t, x, u, p: u, inputs=["u[0]"], outputs=["v[0]"], name="sat", dt=None), None,
     r"block 'sat' lacks the signal\(s\) u_sat\[0\] that the loop connects on the old block 'sat'"),
    (ct.nlsys(None, lambda t, x, u, p: u, inputs=["w[0]"], outputs=["u_sat[0]"], name="sat", dt=None), None,
     r"lacks the signal\(s\) u\[0\] that"),
    (_gain_block(1.0, "pump"), None, r"name = 'pump': the loop 'loop' has no block of that name; its blocks "
                                     r"are traj, flow, dist, noise, sensor, ctrl, sat, plant, err"),
    (_gain_block(1.0, "plant"), "sat", r"block\.name = 'plant': another block of the loop has that name"),
    ("sat", None, r"block = str: expected"),
    (ct.nlsys(None, lambda t, x, u, p: u, inputs=["u[0]"], outputs=["u_sat[0]"], name="sat", dt=0.01), None,
     r"dt = 0\.01 cannot join the loop 'loop' with dt = 0\.002; give the block dt=0\.002 or dt=None \(static\)$"),
    (ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs=["u[0]"], outputs=["u_sat[0]"], states=1,
              name="sat"), None,
     r"^block 'sat': dt = 0 cannot join the loop 'loop' with dt = 0\.002; sample it first: "
     r"mrcontrol\.sampled\(sat, 0\.002\)$"),
])
def test_replace_block_errors(block, name, match):
    with pytest.raises(ParameterError, match=match):
        replace_block(_loop("default")[1], block, name=name)


def test_replace_duplicate_named_block_by_itself():
    loop = _hand_loop()
    twin = ct.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs=["u[0]"], outputs=["y[0]"],
                    states=["x[0]"], name="P")
    with pytest.warns(UserWarning, match="duplicate name"):
        dup = ct.interconnect([loop.syslist[0], loop.syslist[1], twin], connections=[
            [(0, 0), (1, 0)], [(1, 1), (0, 0, -1)], [(2, 0), (1, 0, 0.5)]], inplist=[(1, 0)],
            inputs=["ref"], outlist=[(2, 0)], outputs=["y2"], name="dup", check_unused=False)
    assert [str(c) for c in mr.connections(dup)][-2:] == ["C.u[0] -> P_1.u[0]  (gain 0.5)", "P_1.y[0] -> output y2"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = replace_block(dup, twin, name="P_1")
    _same_loop(new, dup)


def test_replace_block_error_on_a_probe_signal():
    loop = ct.interconnect(_hand_loop().syslist, connections=[["P.u[0]", "C.u[0]"]], outlist=["C.e[0]"],
                           outputs=["e_in"], inplist=[], check_unused=False)
    ctrl = ct.nlsys(None, lambda t, x, u, p: u, inputs=["r[0]"], outputs=["u[0]"], name="C")
    with pytest.raises(ParameterError, match=r"block 'C' lacks the signal\(s\) e\[0\]"):
        replace_block(loop, ctrl)


def test_replace_block_refuses_the_name_of_a_renamed_duplicate():
    """In a loop with two blocks named P, the second is P_1: that name is taken too."""
    loop = _hand_loop()
    twin = loop.syslist[0].copy(name="P")
    with pytest.warns(UserWarning, match="duplicate name"):
        dup = ct.interconnect([loop.syslist[0], loop.syslist[1], twin], connections=[[(0, 0), (1, 0)]],
                              inplist=[(1, 0)], inputs=["ref"], outlist=[(2, 0)], outputs=["y2"], name="dup",
                              check_unused=False)
    block = ct.nlsys(None, lambda t, x, u, p: u[:1], inputs=["r[0]", "e[0]"], outputs=["u[0]"], name="P_1")
    with pytest.raises(ParameterError, match=r"^block\.name = 'P_1': another block of the loop has that name; give "
                                             r"the new block a name not in P, P_1$"):
        replace_block(dup, block, name="C")


def test_replace_block_names_every_missing_signal():
    block = ct.nlsys(None, lambda t, x, u, p: u, inputs=["x[0]"], outputs=["y[0]"], name="sat", dt=None)
    with pytest.raises(ParameterError, match=r"^block 'sat' lacks the signal\(s\) u\[0\], u_sat\[0\] that the loop "
                                             r"connects on the old block 'sat'; give it those labels \(it has "
                                             r"inputs \['x\[0\]'\], outputs \['y\[0\]'\]\)$"):
        replace_block(_loop("default")[1], block)


def test_insert_block_uses_the_named_output():
    _, loop = _loop("default")
    lines = [str(c) for c in mr.connections(insert_block(loop, _two_out(), "sat.u_sat", "plant.u", output="d"))]
    assert "coil.d[0] -> plant.u[0]" in lines and not any(line.startswith("coil.c[0]") for line in lines)


def _relabelled_hand_loop():
    """The hand loop with G (output u[0], like C's) inserted between C and P: P reads G.u[0]."""
    g = ct.nlsys(None, lambda t, x, u, p: u, inputs=["a[0]"], outputs=["u[0]"], name="G", dt=None)
    return insert_block(_hand_loop(), g, "C.u", "P.u")


def _summed_hand_loop():
    """The hand loop where ref also enters C.e, which then reads input ref and -P.y."""
    loop = _hand_loop()
    return ct.interconnect(loop.syslist, connections=[["P.u[0]", "C.u[0]"], ["C.e[0]", "-P.y[0]"]],
                           inplist=[["C.r[0]", "C.e[0]"]], inputs=["ref"], outlist=["P.y[0]"], outputs=["y"],
                           name="summed")


@pytest.mark.parametrize("loop, block, source, sink, match", [
    (_hand_loop, _gain_block(1.0, "H"), "P.y", "C.r",                        # C.r reads a loop input only
     r"^sink = C\.r\[0\]: it does not read P\.y\[0\] in the loop 'hand' \(it reads input ref\); insert"),
    (_summed_hand_loop, _gain_block(1.0, "H"), "C.u", "C.e",
     r"^sink = C\.e\[0\]: it does not read C\.u\[0\] in the loop 'summed' \(it reads input ref, P\.y\[0\]\);"),
    (lambda: insert_block(_hand_loop(), _two_in("F"), "P.y", "C.e", input="a"), _gain_block(1.0, "H"), "P.y",
     "F.b", r"^sink = F\.b\[0\]: it does not read P\.y\[0\] in the loop 'hand' \(it reads nothing\);"),
    (_relabelled_hand_loop, _gain_block(1.0, "H"), "C.u", "P.u",            # P reads G.u[0], not C.u[0]
     r"^sink = P\.u\[0\]: it does not read C\.u\[0\] in the loop 'hand' \(it reads G\.u\[0\]\);"),
    (_vector_loop, ct.nlsys(None, lambda t, x, u, p: u, inputs=["a[0]", "a[1]"], outputs=["b[0]", "b[1]"], name="H",
                            dt=None), "C.u", "C.e",
     r"^sink = C\.e\[0\]: it does not read C\.u\[0\]/u\[1\] in the loop 'vec' \(it reads P\.y\[0\]\);"),
])
def test_insert_block_sink_that_does_not_read_the_source(loop, block, source, sink, match):
    with pytest.raises(ParameterError, match=match):
        insert_block(loop(), block, source, sink)


@pytest.mark.parametrize("sink", ["P.u", ["P.u[0]", "P.u[1]"]])
def test_insert_on_a_whole_vector(sink):
    wide = ct.nlsys(None, lambda t, x, u, p: 4.0 * u, inputs=["a[0]", "a[1]"], outputs=["b[0]", "b[1]"], name="G",
                    dt=None)
    new = insert_block(_vector_loop(), wide, "C.u", sink)
    lines = [str(c) for c in mr.connections(new) if c.kind == "connection"]
    assert lines == ["G.b[0] -> P.u[0]", "G.b[1] -> P.u[1]", "P.y[0] -> C.e[0]  (gain -1)",    # both P.u rewired
                     "P.y[1] -> C.e[1]  (gain -1)", "C.u[0] -> G.a[0]", "C.u[1] -> G.a[1]"]


def _static_loop():
    """Two static blocks in a loop given dt = 0.5, which interconnect cannot infer from them (both dt=None)."""
    s = ct.nlsys(None, lambda t, x, u, p: 2.0 * u, inputs=["a[0]"], outputs=["b[0]"], name="S", dt=None)
    t = ct.nlsys(None, lambda t, x, u, p: u + 1.0, inputs=["c[0]"], outputs=["d[0]"], name="T", dt=None)
    return ct.interconnect([s, t], connections=[["T.c[0]", "S.b[0]"]], inplist=["S.a[0]"], outlist=["T.d[0]"],
                           inputs=["i"], outputs=["o"], dt=0.5, name="st")


@pytest.mark.parametrize("edit", [
    lambda loop: replace_block(loop, loop.syslist[1]),
    lambda loop: insert_block(loop, _gain_block(1.0, "H"), "S.b", "T.c"),
])
def test_the_loop_keeps_its_dt(edit):
    loop = _static_loop()
    assert loop.dt == 0.5
    new = edit(loop)
    assert (new.dt, new.name) == (0.5, "st")
    assert new.output(0, [], [1.5]).tolist() == [4.0]


@pytest.mark.parametrize("entry, gain, B", [
    # x' = -x + u_C, u_C = 2 r + e, e = -y (+ ref when it enters at e); ref enters with the gain
    ("C.r[0]", 0.5, 1.0),
    ("C.r[0]", 2.0, 4.0),                      # a gain of 2, not only gains that differ from 1
    ("C.e[0]", 0.5, 0.5),                      # C's second input: its row is C's offset + 1
    ("C.e[0]", 1.0, 1.0),
])
def test_linear_loop_input_gain_without_probe(entry, gain, B):
    P = ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["u[0]"], outputs=["y[0]"], name="P")
    C = ct.ss([], [], [], [[2.0, 1.0]], inputs=["r[0]", "e[0]"], outputs=["u[0]"], name="C")
    loop = ct.interconnect([P, C], connections=[["P.u[0]", "C.u[0]"], ["C.e[0]", "-P.y[0]"]], inplist=[entry],
                           inputs=["ref"], outlist=["P.y[0]"], outputs=["y"], name="lin", check_unused=False)
    loop.input_map[loop.input_offset[1] + C.input_index[entry[2:]], 0] = gain
    new = replace_block(loop, C)
    _same_loop(new, loop)
    assert isinstance(new, ct.LinearICSystem) and new.connection_type == loop.connection_type == "explicit"
    np.testing.assert_array_equal([new.A, new.B, new.C], [[[-2.0]], [[B]], [[1.0]]])


def test_insert_block_can_expose_the_blocks_outputs():
    sc = mr.Scenario().updated({"simulation.duration": 0.1})
    loop = mr.build_loop(sc)
    gain = ct.nlsys(None, lambda t, x, u, p: 0.5 * u, inputs=["u[0]"], outputs=["u_c[0]"], name="coil",
                         dt=None)
    new = insert_block(loop, gain, "sat.u_sat", "plant.u", expose=True)
    assert new.output_labels == loop.output_labels + ["u_c[0]"]
    resp = ct.input_output_response(new, sc.simulation.times, 0, mr.initial_state(sc, new))
    np.testing.assert_array_equal(mr.signal(resp, "u_c"), 0.5 * mr.signal(resp, "u_sat"))
    k = mr.Kernel(inputs=("u[0]",), outputs=("u_c[0]",), output=lambda t, x, u, p: 0.5 * u)
    batched = insert_block(loop, mr.io_block(k, name="coil", dt=None), "sat.u_sat", "plant.u", expose=True)
    res = mr.batch_response(batched, sc.simulation.times, mr.initial_state(sc, batched), record=["u_c"])
    np.testing.assert_array_equal(res.signals["u_c"][:, 0], mr.signal(resp, "u_c"))
    clash = ct.nlsys(None, lambda t, x, u, p: u, inputs=["u[0]"], outputs=["p[0]"], name="coil", dt=None)
    with pytest.raises(ParameterError, match=r"expose=True: block 'coil''s output\(s\) p\[0\] are already "
                                             r"outputs of the loop"):
        insert_block(loop, clash, "sat.u_sat", "plant.u", expose=True)
    two = ct.nlsys(None, lambda t, x, u, p: np.concatenate([u, u]), inputs=["u[0]"], outputs=["p[0]", "v[0]"],
                   name="coil", dt=None)
    with pytest.raises(ParameterError, match=r"output\(s\) p\[0\], v\[0\] are already outputs"):
        insert_block(loop, two, "sat.u_sat", "plant.u", output="p", expose=True)



def _named_chain(*names):
    """Static gains 2, 3, 4, … in a chain (block i's y feeds block i+1's u, wired by position)."""
    blocks = [ct.nlsys(None, lambda t, x, u, p, k=k: k * u, inputs=["u[0]"], outputs=["y[0]"], name=n)
              for k, n in enumerate(names, start=2)]
    return ct.interconnect(blocks, connections=[[(i + 1, "u[0]"), (i, "y[0]")] for i in range(len(blocks) - 1)],
                           inplist=[(0, "u[0]")], inputs=["r"], outlist=[(len(blocks) - 1, "y[0]")], outputs=["z"],
                           name="chain", warn_duplicate=False)


def _wires(loop):
    return [str(c) for c in mr.connections(loop)]


def test_the_records_compose_edits_name_their_blocks():
    # Connection.source / .destination are block names (or None), as documented, also inside compose.
    from mrcontrol.compose import _records
    records = _records(_loop("kalman")[1])
    names = set(mr.connections(_loop("kalman")[1]).blocks) | {None}
    assert {c.source for c in records} <= names and {c.destination for c in records} <= names
    assert ("sat", "u_sat[0]", "plant", "u[0]") in [(c.source, c.source_signal, c.destination,
                                                      c.destination_signal) for c in records]


def _pass(name, k=1.0, out="w"):
    return ct.nlsys(None, lambda t, x, u, p: k * u, inputs=["u[0]"], outputs=[f"{out}[0]"], name=name)


@pytest.mark.parametrize("edit, wires, gain", [
    (lambda loop: insert_block(loop, _pass("tap"), "g_1.y", "h.u"),
     ["input r -> g.u[0]", "g.y[0] -> g_1.u[0]", "g_1.y[0] -> tap.u[0]", "tap.w[0] -> h.u[0]",
      "h.y[0] -> output z"], 2 * 3 * 1 * 4),
    (lambda loop: insert_block(loop, _pass("tap", 5.0), "g.y", "g_1.u"),
     ["input r -> g.u[0]", "g.y[0] -> tap.u[0]", "tap.w[0] -> g_1.u[0]", "g_1.y[0] -> h.u[0]",
      "h.y[0] -> output z"], 2 * 5 * 3 * 4),
    (lambda loop: replace_block(loop, _pass("k", 7.0, out="y"), name="g"),
     ["input r -> k.u[0]", "k.y[0] -> g.u[0]", "g.y[0] -> h.u[0]", "h.y[0] -> output z"], 7 * 3 * 4),
    (lambda loop: replace_block(loop, _pass("g", 7.0, out="y"), name="g_1"),
     ["input r -> g.u[0]", "g.y[0] -> g_1.u[0]", "g_1.y[0] -> h.u[0]", "h.y[0] -> output z"], 2 * 7 * 4),
])
def test_edits_of_a_loop_with_repeated_block_names(edit, wires, gain):
    # g, g, h (gains 2, 3, 4): the second g is g_1; replacing the first by k makes it g, and each wire
    # follows its blocks.
    loop = _named_chain("g", "g", "h")
    assert _wires(loop) == ["input r -> g.u[0]", "g.y[0] -> g_1.u[0]", "g_1.y[0] -> h.u[0]", "h.y[0] -> output z"]
    new = edit(loop)
    assert _wires(new) == wires
    np.testing.assert_allclose(new.output(0.0, [], [1.0]), [gain])
