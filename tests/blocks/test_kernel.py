"""The kernel adapter: a block's parameters through python-control's ``params``, prepared once per new
value (not once per step), and stacked over the members of a batch (:func:`stack_members`)."""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.blocks.kernel import (
    Kernel,
    _same,
    io_block,
    section_from_params,
    section_params,
    stack_members,
    subsystem_labels,
)
from mrcontrol.errors import ParameterError


def _counting_gain(calls):
    def prepare(values):
        calls.append(dict(values))
        return float(values["gain.k"])

    return Kernel(inputs=("u[0]",), outputs=("y[0]",), output=lambda t, x, u, p: p * u,
                  params={"gain.k": 2.0}, prepare=prepare)


def _delay():
    return Kernel(inputs=("u[0]",), outputs=("y[0]",), states=("s[0]",), output=lambda t, x, u, p: x,
                  update=lambda t, x, u, p: u + 1.0, direct=())


def _ring(calls):
    g, d = io_block(_counting_gain(calls), name="g", dt=None), io_block(_delay(), name="d", dt=0.1)
    return control.interconnect([g, d], connections=[["g.u", "d.y"], ["d.u", "g.y"]], inplist=[],
                                outlist=["d.y"], outputs=["s"])


def test_a_parameter_is_prepared_once_per_run_not_per_step():
    calls = []
    loop = _ring(calls)
    assert len(calls) == 1                               # the defaults, when the kernel was wrapped
    t = np.arange(200) * 0.1
    resp = control.input_output_response(loop, t, 0, [0.0], params={"gain.k": 0.5})
    assert [c["gain.k"] for c in calls] == [2.0, 0.5]    # once for the new value, not once per step
    # s_{k+1} = 0.5 s_k + 1 from 0: s_k = 2 (1 - 0.5^k)
    np.testing.assert_allclose(resp.outputs[0], 2.0 * (1.0 - 0.5 ** np.arange(200)), rtol=1e-15)
    control.input_output_response(loop, t, 0, [0.0], params={"gain.k": 0.5})
    assert len(calls) == 2                               # the same value again: nothing to prepare


def test_the_batched_runner_prepares_each_distinct_value_once():
    calls = []
    loop = _ring(calls)
    del calls[:]
    res = mr.batch_response(loop, np.arange(50) * 0.1, [0.0], params={"gain.k": [0.5, 0.25, 0.5, 0.5]})
    assert sorted(c["gain.k"] for c in calls) == [0.25, 0.5]
    k = np.array([0.5, 0.25, 0.5, 0.5])[:, None]
    n = np.arange(50)[None, :]
    np.testing.assert_allclose(res.signals["s"][0], (1 - k ** n) / (1 - k), rtol=1e-14)


def test_kernel_prepared_ignores_names_it_does_not_declare():
    calls = []
    k = _counting_gain(calls)
    assert k.prepared({"gain.k": 3.0, "controller.Gbar": 1.0}) == 3.0
    assert calls[-1] == {"gain.k": 3.0}


def test_a_block_without_prepare_reads_the_dict_of_its_values():
    k = Kernel(inputs=("u[0]",), outputs=("y[0]",), params={"a.x": 1.0, "a.y": 2.0},
               output=lambda t, x, u, p: p["a.x"] * u + p["a.y"])
    blk = io_block(k, name="a", dt=None)
    assert blk.params == {"a.x": 1.0, "a.y": 2.0}
    assert blk.output(0.0, [], [3.0]).tolist() == [5.0]
    assert blk.output(0.0, [], [3.0], params={"a.y": -1.0}).tolist() == [2.0]


@pytest.mark.parametrize("values, want", [
    ([1.0, 2.0, 3.0], np.array([1.0, 2.0, 3.0])),
    ([1, 2], np.array([1.0, 2.0])),                                             # ints become floats
    ([True, False], np.array([1.0, 0.0])),                                      # so do bools
    ([np.ones((2, 1)), 2.0 * np.ones((2, 1))], np.array([[1.0, 2.0], [1.0, 2.0]])),
    ([np.array([[1]]), np.array([[2]])], np.array([[1.0, 2.0]])),               # an int column
    ([0.5, np.array([[1.0], [2.0]])], np.array([[0.5, 1.0], [0.5, 2.0]])),      # a per-axis column
    ([np.zeros((1, 2, 1)), np.ones((1, 2, 1))], np.array([[[0.0, 1.0], [0.0, 1.0]]])),  # along the last axis
    ([np.array(1.5), np.array(2.5)], np.array([1.5, 2.5])),                    # 0-d arrays are numbers
    ([np.array(1.5), 2.5, np.float64(3.5)], np.array([1.5, 2.5, 3.5])),
])
def test_stack_members_numbers_and_columns(values, want):
    got = stack_members(values)
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.float64


def test_stack_members_keeps_equal_values_and_recurses_into_named_tuples():
    g = [mr.control_gains(mr.Controller(Gbar=x)) for x in (0.001, 0.002)]
    s = stack_members(g)
    assert type(s) is type(g[0]) and s.Kd == 20.0 and s.central is False
    np.testing.assert_array_equal(s.Gbar, [0.001, 0.002])
    table = np.zeros((1, 5, 1))
    assert stack_members([table, table.copy()]) is table


@pytest.mark.parametrize("values, pattern", [
    (["tdc", "tdc-tsm"], r"members differ in a value of type str; prepare must turn"),
    (["tdc", 1.0], r"^parameters: members differ in a value of type float, str; prepare must turn parameters "
                   r"that differ between members into numbers$"),
    ([np.ones(3), np.zeros(3)], r"^parameters: members differ in an array of shape \(3,\); a prepared array "
                                r"must end in an axis of length 1"),
    ([(1.0, "a"), (2.0, "b")], r"^parameters\[1\]: members differ in a value of type str;"),      # the field
    ([{"mode": "a"}, {"mode": "b"}], r"^parameters\['mode'\]: members differ in a value of type str;"),
    ([(1.0, 2.0), (1.0,)], r"^parameters: members differ in a value of type tuple;"),      # lengths differ
    ([(1.0,), [2.0]], r"^parameters: members differ in a value of type list, tuple;"),      # not all tuples
    ([{"a": 1.0}, {"b": 1.0}], r"^parameters: members differ in a value of type dict;"),     # keys differ
    ([{"a": 1.0}, (1.0,)], r"^parameters: members differ in a value of type dict, tuple;"),  # not all dicts
])
def test_stack_members_refuses_what_cannot_be_batched(values, pattern):
    with pytest.raises(ParameterError, match=pattern):
        stack_members(values)


def test_section_params_and_back_validate_through_the_dataclass():
    a = mr.Actuator(u_max=0.07, limit="norm")
    values = section_params("actuator", a, ["u_max"])
    assert values == {"actuator.u_max": 0.07}
    assert section_from_params(mr.Actuator, "actuator", values, ["u_max"], limit="norm") == a
    with pytest.raises(ParameterError, match=r"actuator\.u_max = -1\.0: must be > 0"):
        section_from_params(mr.Actuator, "actuator", {"actuator.u_max": -1.0}, ["u_max"])


def test_an_array_parameter_value_is_compared_by_value():
    # A dict with an equal array value is not a change; a different one is.
    calls = []
    k = Kernel(inputs=("u[0]",), outputs=("y[0]",), params={"w.v": np.array([1.0, 2.0])},
               prepare=lambda v: calls.append(v["w.v"].copy()) or float(v["w.v"].sum()),
               output=lambda t, x, u, p: p * u)
    blk = io_block(k, name="w", dt=None)
    assert blk.output(0.0, [], [1.0], params={"w.v": np.array([1.0, 2.0])}).tolist() == [3.0]
    assert len(calls) == 1
    assert blk.output(0.0, [], [1.0], params={"w.v": np.array([1.0, 5.0])}).tolist() == [6.0]
    assert len(calls) == 2


@pytest.mark.parametrize("a, b, same", [
    (1.5, float("1.5"), True),                        # equal numbers, not the same object
    (1, 1.0, False),                                  # an int is not a float: prepared again
    (None, None, True),
    (np.array([1.0, 2.0]), [1.0, 2.0], True),         # an array and a list of its values
    ([1.0, 2.0], np.array([1.0, 2.0]), True),
    (np.array([1.0, 2.0]), np.array([1.0, 5.0]), False),
    (np.ones(2), np.ones((2, 1)), False),             # the same values in another shape
    ((1.0, np.zeros(2)), [1.0, np.zeros(2)], True),
    ((1.0,), (1.0, 2.0), False),
    (("a", "b"), "ab", False),                        # a string is no tuple of its letters
    ({"x": 1.5}, {"x": float("1.5")}, True),
    ({"x": 1.5}, {"x": 2.5}, False),
    ({"x": 1.5}, {"y": 1.5}, False),
    ({"x": 1.5}, ["x"], False),                       # a list is no dict
])
def test_parameter_values_are_compared_by_value_and_type(a, b, same):
    assert _same(a, b) is same


@pytest.mark.parametrize("direct, want", [
    (None, [0, 1, 2]),                                # None: every input feeds through
    (("v",), [2]),
    (("p",), [0, 1]),
    ((), []),
])
def test_direct_inputs_by_base_name(direct, want):
    k = Kernel(inputs=("p[0]", "p[1]", "v[0]"), outputs=("y[0]",), direct=direct)
    assert k.direct_inputs() == want


def test_subsystem_labels_are_the_ones_interconnect_gives():
    k = Kernel(inputs=("u[0]",), outputs=("y[0]",), states=("p[0]", "p[1]"), direct=(),
               output=lambda t, x, u, p: x[:1], update=lambda t, x, u, p: x)
    loop = control.interconnect([io_block(k, name="plant", dt=0.1)], inplist=["plant.u"], outlist=["plant.y"],
                                inputs=["u"], outputs=["y"])
    assert subsystem_labels("plant", "p", 2) == ["plant_p[0]", "plant_p[1]"] == loop.state_labels


def _recording(seen):
    """Records what the adapter hands the kernel; its output and update are bool columns."""
    def output(t, x, u, p):
        seen.append(("output", t, x.dtype, x.shape, u.dtype, u.shape))
        return x[2:] + t * u[1:] > p["r.level"]

    def update(t, x, u, p):
        seen.append(("update", t, x.dtype, x.shape, u.dtype, u.shape))
        return x + t * u[:1] > p["r.level"]
    return Kernel(inputs=("u[0]", "u[1]"), outputs=("y[0]",), states=("s[0]", "s[1]", "s[2]"),
                  output=output, update=update, params={"r.level": 10.0})


@pytest.mark.parametrize("call, params, want", [
    # x = (1, 2, 3), u = (4, 5), t = 2: output 3 + 2 * 5 = 13, update (1, 2, 3) + 2 * 4 = (9, 10, 11)
    ("output", None, [1.0]),
    ("output", {"r.level": 13.5}, [0.0]),
    ("dynamics", None, [0.0, 0.0, 1.0]),
    ("dynamics", {"r.level": 8.5}, [1.0, 1.0, 1.0]),
])
def test_the_adapter_hands_the_kernel_float_columns_and_the_time(call, params, want):
    seen = []
    blk = io_block(_recording(seen), name="r", dt=0.1)
    got = getattr(blk, call)(2.0, [1, 2, 3], [4, 5], params)              # ints, as a user may pass them
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.float64                                           # not the kernel's bools
    assert seen == [(call.replace("dynamics", "update"), 2.0, np.float64, (3, 1), np.float64, (2, 1))]


@pytest.mark.parametrize("fcn, want", [("outfcn", [1.0]), ("updfcn", [0.0, 0.0, 1.0])])
def test_the_wrapped_functions_fill_in_the_defaults_a_params_dict_lacks(fcn, want):
    blk = io_block(_recording([]), name="r", dt=0.1)
    got = getattr(blk, fcn)(2.0, np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0]), {"other.k": 1.0})
    np.testing.assert_array_equal(got, want)


def test_a_block_without_outputs_is_a_python_control_block():
    # a sink: a state that sums its input, no outputs; python-control calls its output all the same
    k = Kernel(inputs=("x[0]",), outputs=(), states=("s[0]",), output=lambda t, x, u, p: x[:0],
               update=lambda t, x, u, p: x + u, direct=())
    sink = io_block(k, name="sink", dt=0.1)
    out = sink.output(0.0, [2.0], [1.0])
    assert isinstance(out, np.ndarray) and out.shape == (0,)
    resp = control.input_output_response(sink, np.arange(4) * 0.1, [1.0, 2.0, 3.0, 4.0], [0.5])
    np.testing.assert_array_equal(resp.states[0], [0.5, 1.5, 3.5, 6.5])
