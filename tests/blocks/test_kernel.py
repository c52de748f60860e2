"""The kernel adapter: a block's parameters through python-control's ``params``, prepared once per new
value (not once per step), and stacked over the members of a batch (:func:`stack_members`)."""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.blocks.kernel import Kernel, io_block, section_from_params, section_params, stack_members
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
    ([True, False], np.array([1.0, 0.0])),
    ([np.ones((2, 1)), 2.0 * np.ones((2, 1))], np.array([[1.0, 2.0], [1.0, 2.0]])),
    ([0.5, np.array([[1.0], [2.0]])], np.array([[0.5, 1.0], [0.5, 2.0]])),      # a per-axis column
])
def test_stack_members_numbers_and_columns(values, want):
    np.testing.assert_array_equal(stack_members(values), want)


def test_stack_members_keeps_equal_values_and_recurses_into_named_tuples():
    g = [mr.control_gains(mr.Controller(Gbar=x)) for x in (0.001, 0.002)]
    s = stack_members(g)
    assert type(s) is type(g[0]) and s.Kd == 20.0 and s.central is False
    np.testing.assert_array_equal(s.Gbar, [0.001, 0.002])
    table = np.zeros((1, 5, 1))
    assert stack_members([table, table.copy()]) is table


@pytest.mark.parametrize("values, pattern", [
    (["tdc", "tdc-tsm"], r"members differ in a value of type str; prepare must turn"),
    ([np.ones(3), np.zeros(3)], r"members differ in an array of shape \(3,\); a prepared array must end in "
                                r"an axis of length 1"),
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
