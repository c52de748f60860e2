"""OrderedLoop: python-control's InterconnectedSystem with its signals found in one pass in feedthrough order.

Its signals must equal python-control's own sweep to the last bit, in every python-control tool that
calls them (input_output_response, linearize, find_operating_point, dynamics/output), on the thesis loop
and on loops wired by hand, including blocks without a kernel; a loop it cannot order falls back to
the sweep.
"""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.scheduling import OrderedLoop, direct_inputs, feedthrough_order, ordered

SHORT = {"simulation.duration": 0.4}


def _stock(loop):
    """The same interconnection, evaluated by python-control's own sweep."""
    stock = control.InterconnectedSystem.__new__(control.InterconnectedSystem)
    stock.__dict__.update(loop.__dict__)
    return stock


@pytest.mark.parametrize("change", [
    {}, {"sensor.noise": "uniform"}, {"filter.placement": "feedback"}, {"filter.placement": "command"},
    {"filter.placement": "velocity"}, {"filter.placement": "kalman", "sensor.noise": "uniform"},
    {"filter.placement": "observer", "sensor.noise": "uniform"}, {"trajectory.preset": "thesis-2d"},
])
def test_the_ordered_loop_equals_python_controls_sweep_bit_for_bit(change):
    sc = mr.Scenario().updated(change).updated(SHORT)
    loop = mr.build_loop(sc)
    assert isinstance(loop, OrderedLoop) and isinstance(loop, control.InterconnectedSystem)
    t, x0 = sc.simulation.times, mr.initial_state(sc, loop)
    a = control.input_output_response(loop, t, 0, x0)
    b = control.input_output_response(_stock(loop), t, 0, x0)
    np.testing.assert_array_equal(a.outputs, b.outputs)
    np.testing.assert_array_equal(a.states, b.states)


def test_each_block_output_runs_once_per_step_instead_of_once_per_sweep():
    sc = mr.Scenario().updated({"simulation.duration": 0.2})
    loop = mr.build_loop(sc)
    calls = {}
    for sys in loop.syslist:
        def counted(t, x, u, params, f=sys.outfcn, name=sys.name):
            calls[name] = calls.get(name, 0) + 1
            return f(t, x, u, params)
        sys.outfcn = counted
    n = len(sc.simulation.times)
    control.input_output_response(loop, sc.simulation.times, 0, mr.initial_state(sc, loop))
    assert calls == {s.name: n for s in loop.syslist}          # the update reuses the output's pass
    calls.clear()
    control.input_output_response(_stock(loop), sc.simulation.times, 0, mr.initial_state(sc, loop))
    assert min(calls.values()) >= 4 * n                         # the sweep: two calls, several sweeps each


def test_linearize_and_find_operating_point_equal_the_sweeps():
    sc = mr.Scenario().updated({"blood.flow.amplitude": 0.0, "simulation.duration": 1.0})
    loop = mr.build_loop(sc)
    x0 = mr.initial_state(sc, loop)
    a = control.linearize(loop, x0, [], params={"controller.Gbar": 0.0006})
    b = control.linearize(_stock(loop), x0, [], params={"controller.Gbar": 0.0006})
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.C, b.C)
    np.testing.assert_array_equal(loop.dynamics(0.5, x0, []), _stock(loop).dynamics(0.5, x0, []))
    np.testing.assert_array_equal(loop.output(0.5, x0, []), _stock(loop).output(0.5, x0, []))


def test_a_new_params_dict_is_not_answered_from_the_last_point():
    sc = mr.Scenario().updated(SHORT)
    loop = mr.build_loop(sc)
    x0 = mr.initial_state(sc, loop)
    u1 = loop.output(0.1, x0, [], params={"controller.Gbar": 0.001})
    u2 = loop.output(0.1, x0, [], params={"controller.Gbar": 0.002})     # same t, x, u: new params
    rows = [i for i, lab in enumerate(loop.output_labels) if lab == "u[0]"]
    assert u2[rows[0]] != u1[rows[0]]
    assert u2[rows[0]] == pytest.approx(2 * u1[rows[0]], rel=1e-12)      # u_0 = Ḡ a_d at rest


def _gain_block(name, k, direct=True):
    # A plain control.nlsys block without a kernel: y = k u (static) or y = x, x' = k u (no feedthrough)
    if direct:
        return control.nlsys(None, lambda t, x, u, p: k * u, inputs=["u"], outputs=["y"], name=name, dt=0.1)
    return control.nlsys(lambda t, x, u, p: x + k * u, lambda t, x, u, p: x, inputs=["u"], outputs=["y"],
                         states=["x"], name=name, dt=0.1)


def test_a_hand_wired_loop_of_plain_blocks_is_ordered_and_equals_the_sweep():
    loop = control.interconnect([_gain_block("a", 0.5, direct=False), _gain_block("b", -0.3)],
                                connections=[["a.u", "b.y"], ["b.u", "a.y"]], inplist=[], outlist=["a.y", "b.y"],
                                outputs=["ya", "yb"], name="hand")
    fast = ordered(loop)
    assert isinstance(fast, OrderedLoop) and not isinstance(loop, OrderedLoop)   # a copy; the user's loop kept
    t = np.arange(0, 2.0, 0.1)
    a = control.input_output_response(fast, t, 0, [1.0])
    b = control.input_output_response(loop, t, 0, [1.0])
    np.testing.assert_array_equal(a.outputs, b.outputs)
    assert a.outputs[0, 1] == pytest.approx(1.0 - 0.15)                          # x1 = x0 + 0.5 (-0.3 x0)
    assert ordered(fast) is fast


def test_a_loop_it_cannot_order_falls_back_to_the_sweep():
    # two blocks without kernels are taken to feed every input through: a cycle, so the sweep decides
    # (and python-control's own answer for a real algebraic loop is kept); the time reaches the blocks
    clock = control.nlsys(None, lambda t, x, u, p: t + 0.0 * u, inputs=["u"], outputs=["y"], name="c", dt=0.1)
    loop = control.interconnect([_gain_block("a", 0.5), _gain_block("b", -0.3), clock],
                                connections=[["a.u", "b.y"], ["b.u", "a.y"], ["c.u", "a.y"]], inplist=[],
                                outlist=["a.y", "c.y"], outputs=["ya", "t"], name="cycle")
    fast = ordered(loop)
    assert fast._schedule() == ()
    np.testing.assert_array_equal(fast.output(0.7, [], []), loop.output(0.7, [], []))
    assert fast.output(0.7, [], [])[1] == 0.7


def test_an_external_input_reaches_the_ordered_blocks_as_in_the_sweep():
    # g.y = 2 w from the external input w; h accumulates g.y and k accumulates w itself (no feedthrough)
    gain = _gain_block("g", 2.0)
    hold, acc = _gain_block("h", 1.0, direct=False), _gain_block("k", 0.5, direct=False)
    loop = control.interconnect([gain, hold, acc], connections=[["h.u", "g.y"]], inplist=[["g.u", "k.u"]],
                                outlist=["g.y", "h.y", "k.y"], inputs=["w"], outputs=["gy", "hy", "ky"],
                                name="ext")
    fast = ordered(loop)
    t = np.arange(6) * 0.1
    w = np.array([1.0, -2.0, 0.5, 0.0, 3.0, -1.0])
    a = control.input_output_response(fast, t, w, [0.25, 0.0])
    b = control.input_output_response(_stock(fast), t, w, [0.25, 0.0])
    np.testing.assert_array_equal(a.outputs, b.outputs)
    np.testing.assert_array_equal(a.outputs[0], 2.0 * w)
    np.testing.assert_allclose(a.outputs[2], np.concatenate([[0.0], np.cumsum(0.5 * w)[:-1]]), rtol=1e-15)


@pytest.mark.parametrize("D, direct", [
    ([[0.0, 2.0]], [1]), ([[0.0, 0.0]], []), ([[1.0, 0.0], [0.0, 0.0]], [0]), ([[0.0, 0.0], [0.0, -1.0]], [1]),
    ([[3.0, 1.0]], [0, 1]),
])
def test_a_linear_blocks_direct_inputs_are_the_nonzero_columns_of_D(D, direct):
    D = np.array(D)
    sys = control.ss(-np.eye(1), np.ones((1, D.shape[1])), np.ones((D.shape[0], 1)), D)
    assert direct_inputs(sys) == direct


def test_direct_inputs_and_the_order():
    loop = mr.build_loop(mr.Scenario())
    names = [s.name for s in loop.syslist]
    assert direct_inputs(loop.syslist[names.index("plant")]) == []
    assert direct_inputs(control.nlsys(None, lambda t, x, u, p: u, inputs=2, outputs=1)) == [0, 1]
    order = [s.name for s, *_ in loop._schedule()]
    for before, after in [("plant", "sensor"), ("noise", "sensor"), ("sensor", "ctrl"), ("traj", "ctrl"),
                          ("ctrl", "sat"), ("traj", "err"), ("plant", "err")]:
        assert order.index(before) < order.index(after), (before, after)
    cm = np.array([[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(mr.AlgebraicLoopError, match="algebraic loop through direct-feedthrough blocks: a, b"):
        feedthrough_order([[0], [0]], [slice(0, 1), slice(1, 2)], [slice(0, 1), slice(1, 2)], cm, ["a", "b"])


@pytest.mark.parametrize("bad", [control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), "loop", None])
def test_ordered_refuses_what_is_not_a_nonlinear_interconnection(bad):
    name = type(bad).__name__
    with pytest.raises(mr.ParameterError, match=rf"^loop = {name}: expected a nonlinear control\.InterconnectedSystem "
                                                r"\(from control\.interconnect of NonlinearIOSystem blocks\)$"):
        ordered(bad)


def test_compose_keeps_the_loop_ordered():
    sc = mr.Scenario().updated(SHORT)
    loop = mr.build_loop(sc)
    gain = mr.io_block(mr.Kernel(inputs=("u[0]",), outputs=("y[0]",), output=lambda t, x, u, p: 1.0 * u),
                       name="g", dt=None)
    new = mr.insert_block(loop, gain, "sat.u_sat", "plant.u")
    assert isinstance(new, OrderedLoop)
    t, x0 = sc.simulation.times, mr.initial_state(sc, new)
    np.testing.assert_array_equal(control.input_output_response(new, t, 0, x0).outputs,
                                  control.input_output_response(_stock(new), t, 0, x0).outputs)


# signal_layout: blocks 0..3 with outputs of 2, 1, 1 and 3 rows (rows 0-1, 2, 3, 4-6)
OUTS = [slice(0, 2), slice(2, 3), slice(3, 4), slice(4, 7)]


@pytest.mark.parametrize("sources, order", [
    ([None, None, None, None], [0, 1, 2, 3]),                    # nobody reads: the list's order
    ([None, None, None, [3, 4, 5, 6, 0, 1]], [1, 2, 3, 0]),      # block 3 reads 2, then 3, then 0
    ([None, None, [2, 0, 1], None], [1, 0, 2, 3]),
    ([None, None, [2, 0], None], [0, 1, 2, 3]),                  # part of block 0: not a whole output
    ([None, None, [0, 1, 2], [2, 3]], [0, 1, 2, 3]),             # two wishes that agree
    # the larger wish (3 rows: 1 after 0) is granted first, the smaller (0 after 2) contradicts nothing
    ([None, [3, 0, 1], [0, 1, 2], None], [2, 0, 1, 3]),
    ([None, [0, 1, 3], [2, 3], None], [0, 2, 1, 3]),             # 0 -> 2 granted, then 1 -> 2 refused
    ([[2, 0, 1], [0, 1, 2], None, None], [1, 0, 2, 3]),          # 1 -> 0 granted; 0 -> 1 would close a cycle
    ([None, None, [4, 5, 6, 4, 5, 6], None], [0, 1, 2, 3]),      # the same block twice
    ([None, None, None, [3, 2, 0]], [0, 1, 2, 3]),                # 2 then 1, then part of 0: refused whole
])
def test_signal_layout_serves_whole_outputs_in_order(sources, order):
    assert mr.scheduling.signal_layout(OUTS, sources) == order


def test_signal_layout_places_every_block_once_and_keeps_blocks_without_outputs():
    outs = [slice(0, 1), slice(1, 1), slice(1, 3)]            # block 1 has no outputs
    order = mr.scheduling.signal_layout(outs, [[1, 2, 0], None, None])
    assert order == [1, 2, 0]
    assert mr.scheduling.signal_layout(outs, [None, None, None]) == [0, 1, 2]
    outs = [slice(0, 1), slice(1, 3), slice(1, 1)]            # now the block without outputs comes last
    assert mr.scheduling.signal_layout(outs, [[1, 2, 0], None, None]) == [1, 0, 2]


def test_signal_layout_goes_on_after_a_refused_wish():
    # five one-row blocks: 0 -> 1 -> 2 granted, then 3 -> 1 refused (1 follows 0), then 4 -> 3 granted
    outs = [slice(i, i + 1) for i in range(5)]
    assert mr.scheduling.signal_layout(outs, [[3, 1], [4, 3], None, None, [0, 1, 2]]) == [0, 1, 2, 4, 3]


def test_signal_layout_follows_the_rows_not_the_block_numbers():
    # blocks listed out of row order: the layout starts from the block whose rows come first
    outs = [slice(2, 3), slice(0, 2), slice(3, 4)]
    assert mr.scheduling.signal_layout(outs, [None, None, None]) == [1, 0, 2]
    assert mr.scheduling.signal_layout(outs, [None, [3, 2], None]) == [1, 2, 0]


def test_the_thesis_loop_gives_the_controller_a_view_and_the_same_bits():
    # In the runner's layout the controller reads y, p_d, v_d, a_d, u_sat, u_cmd as one run of rows
    # (a view); the run is bit for bit the one without the layout.
    from mrcontrol import batch, engine
    sc = mr.Scenario().updated({"sensor.noise": "uniform", "simulation.duration": 0.2})
    loop = mr.build_loop(sc)
    p = batch.plan(loop)
    laid = {rec.name: rec for rec in engine._laid_out(p).blocks}
    assert isinstance(laid["ctrl"].gather, slice)
    assert not isinstance({r.name: r for r in p.blocks}["ctrl"].gather, slice)
    x0 = mr.initial_state(sc, loop)[:, None]
    params = [mr.scenario_params(sc, loop.params)]
    with_layout = batch.run_kernels(p, x0, sc.simulation.times, params=params)
    original = engine._laid_out
    try:
        engine._laid_out = lambda plan_: plan_
        without = batch.run_kernels(p, x0, sc.simulation.times, params=params)
    finally:
        engine._laid_out = original
    assert with_layout.keys() == without.keys()
    for name in with_layout:
        np.testing.assert_array_equal(with_layout[name], without[name])
