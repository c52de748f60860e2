"""A user's nlsys blocks run once a step for every member when their functions broadcast over a trailing
member axis, else member by member, with the same results as control.input_output_response; and a loop's
external inputs (``inputs=``/``U=``) reach every member as input_output_response's ``U`` does."""

import re

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.control_blocks import member_by_member_reason, nlsys_kernel, vectorized
from mrcontrol.errors import AlgebraicLoopError, ParameterError

DT = 0.01
T = np.arange(151) * DT
GAINS = [-2.0, -1.0, -4.0]

# (name, the plant's derivative, whether it broadcasts, what the reason for running member by member says)
DERIVATIVES = [
    ("broadcasts", lambda t, x, u, p: p["a"] * x + 3.0 * u - 0.1 * x ** 3, True, None),
    ("float() of a member", lambda t, x, u, p: [p["a"] * float(x[0]) + 3.0 * float(u[0])], False,
     r"raised TypeError on 4 members at once"),
    ("an if on a value", lambda t, x, u, p: p["a"] * x + (3.0 * u if u[0] > 0 else 0.0 * u), False,
     r"raised ValueError"),
    ("reduces over members", lambda t, x, u, p: p["a"] * x + 3.0 * u - 0.01 * np.max(x), False,
     r"gave other values on 4 members at once than one member at a time"),
    ("flattens", lambda t, x, u, p: (p["a"] * x + 3.0 * u).ravel()[:1], False, r"cannot reshape array of size 1"),
]


def _loop(f, **plant_kwargs):
    ref = control.nlsys(None, lambda t, x, u, p: np.array([p["r"] if t >= 0.1 else 0.0]), inputs=0, outputs="r",
                        name="ref", dt=DT, params={"r": 1.0})
    err = control.summing_junction(inputs=["r", "-y"], output="e", name="err")
    pi = control.ss([[1.0]], [[DT]], [[2.0]], [[0.5]], dt=DT, name="pi", inputs="e", outputs="u", states="z")
    plant = mr.sampled(control.nlsys(f, lambda t, x, u, p: x, inputs="u", outputs="y", states="x", name="plant",
                                     params={"a": -2.0}, **plant_kwargs), DT)
    return control.interconnect([ref, err, pi, plant], inplist=[], outlist=["y", "u"], outputs=["y", "u"])


@pytest.mark.parametrize("name, f, broadcasts, reason", DERIVATIVES, ids=[d[0] for d in DERIVATIVES])
def test_each_member_equals_input_output_response_whether_or_not_the_functions_broadcast(name, f, broadcasts,
                                                                                        reason):
    loop = _loop(f)
    res = mr.batch_response(loop, T, np.zeros(2), params={"a": GAINS, "r": [1.0, 0.5, 2.0]})
    for m, (a, r) in enumerate(zip(GAINS, [1.0, 0.5, 2.0])):
        ref = control.input_output_response(loop, T, 0, np.zeros(2), params={"a": a, "r": r})
        np.testing.assert_array_equal(res.signals["y"][0, m], ref.outputs[0])
        np.testing.assert_array_equal(res.signals["u"][0, m], ref.outputs[1])
    assert ("plant" not in res.member_by_member) == broadcasts
    if reason:
        assert re.match(r"its update function .*" + reason, res.member_by_member["plant"])
    assert "ref" not in res.member_by_member     # a source whose parameter varies, run at once


def test_a_source_with_a_parameter_per_member_gives_each_member_its_own_value():
    ref = control.nlsys(None, lambda t, x, u, p: [float(p["r"])], inputs=0, outputs="r", name="ref", dt=DT,
                        params={"r": 1.0})
    hold = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], dt=DT, name="hold", inputs="r", outputs="y")
    loop = control.interconnect([ref, hold], inplist=[], outlist=["y"], outputs=["y"])
    res = mr.batch_response(loop, T[:5], np.zeros(1), params={"r": [1.0, 2.0, 3.0]})
    assert res.signals["y"][0, :, -1].tolist() == [1.0, 2.0, 3.0]
    assert "ref" in res.member_by_member         # float(): one member at a time


def test_a_function_that_broadcasts_at_the_probes_but_not_with_a_parameter_per_member_falls_back():
    # (1, 1) @ u works on shared parameters, not on a gain array (B,): found at the run's first step
    f = lambda t, x, u, p: np.array([[p["a"]]]) @ x + 3.0 * u           # noqa: E731
    loop = _loop(f)
    res = mr.batch_response(loop, T, np.zeros(2), params={"a": GAINS})
    ref = control.input_output_response(loop, T, 0, np.zeros(2), params={"a": GAINS[2]})
    np.testing.assert_array_equal(res.signals["y"][0, 2], ref.outputs[0])
    assert res.member_by_member["plant"].startswith("its update function")
    assert "plant" not in mr.batch_response(loop, T, np.zeros(2), params={"a": -3.0}).member_by_member


def test_a_wrong_declaration_is_refused_at_the_first_step_naming_the_block():
    loop = _loop(lambda t, x, u, p: p["a"] * x + 3.0 * u - 0.01 * np.max(x))
    vectorized(loop.syslist[3])                  # the sampled plant: declared, but it reduces over members
    with pytest.raises(ParameterError, match=r"^block 'plant' was declared vectorized, but its update function "
                                             r"gave other values .*; declare mrcontrol\.vectorized\(plant, False\)$"):
        mr.batch_response(loop, T, np.zeros((2, 3)) + [[0.0], [0.1]] * np.arange(3))


def test_a_declaration_is_honoured():
    loop = _loop(DERIVATIVES[0][1])
    vectorized(loop.syslist[3], False)
    res = mr.batch_response(loop, T, np.zeros(2), params={"a": GAINS})
    assert res.member_by_member == {"plant": "declared: vectorized=False"}
    assert mr.vectorized is vectorized


@pytest.mark.parametrize("args, match", [
    ((control.ss(1, 1, 1, 0, dt=DT),), r"^vectorized\(StateSpace\): takes a control\.NonlinearIOSystem$"),
    ((control.nlsys(None, lambda t, x, u, p: u, inputs=1, outputs=1), "yes"),
     r"^vectorized\(flag='yes'\): must be True or False$"),
])
def test_vectorized_refuses_what_it_cannot_honour(args, match):
    with pytest.raises(ParameterError, match=match):
        vectorized(*args)


def test_a_kernel_says_why_it_runs_member_by_member():
    gain = control.nlsys(None, lambda t, x, u, p: p["k"] * u, inputs="u", outputs="y", params={"k": 2.0})
    assert member_by_member_reason(nlsys_kernel(gain)) is None
    assert member_by_member_reason(nlsys_kernel(gain, vectorized=False)) == "declared: vectorized=False"
    assert member_by_member_reason(mr.blocks.kernel.Kernel(inputs=(), outputs=("y",), states=(),
                                                           output=lambda t, x, u, p: 0.0)) is None
    with pytest.raises(ParameterError, match=r"^vectorized = 'x': must be True, False or None"):
        nlsys_kernel(gain, vectorized="x")


def test_a_function_returning_nan_is_refused_naming_the_block_and_the_time():
    loop = _loop(lambda t, x, u, p: p["a"] * x + 3.0 * u + np.sqrt(-1.0 - 0.0 * x))
    with pytest.raises(ParameterError, match=r"^block 'plant': its update function returned NaN at t = 0 s "
                                             r"\(member 0\) from a finite state and inputs"):
        mr.batch_response(loop, T, np.zeros(2))


# --- external inputs -------------------------------------------------------------------------------------

def _open_loop():
    plant = control.ss(control.c2d(control.tf([1], [0.5, 1]), DT), name="plant", inputs="u", outputs="y")
    ctrl = control.ss(control.c2d(control.tf([2, 4], [1, 0]), DT), name="ctrl", inputs="e", outputs="u")
    err = control.summing_junction(inputs=["r", "-y", "d"], output="e", name="err")
    return control.interconnect([plant, ctrl, err], inplist=["err.r", "err.d"], inputs=["r", "d"],
                                outlist=["y", "u"], outputs=["y", "u"])


STEP = np.where(T >= 0.1, 1.0, 0.0)
SHARED_INPUTS = [
    ("a number", 0.5),
    ("an array (2, n_t)", np.stack([STEP, 0.1 * np.sin(T)])),
    ("a list of a series and a number", [STEP, 0.2]),
]


@pytest.mark.parametrize("name, u", SHARED_INPUTS, ids=[s[0] for s in SHARED_INPUTS])
def test_shared_inputs_are_read_as_input_output_response_reads_them(name, u):
    loop = _open_loop()
    ref = control.input_output_response(loop, T, u, 0)
    for kwargs in ({"inputs": u}, {"U": u}):
        res = mr.batch_response(loop, T, np.zeros(loop.nstates), **kwargs)
        np.testing.assert_array_equal(res.signals["y"][0, 0], ref.outputs[0])
        np.testing.assert_array_equal(res.signals["u"][0, 0], ref.outputs[1])
    one = mr.loop_response(loop, T, np.zeros(loop.nstates), inputs=u)
    np.testing.assert_array_equal(one.outputs, ref.outputs)
    np.testing.assert_array_equal(one.inputs, ref.inputs)


def test_inputs_per_member_give_each_member_its_own_series():
    loop, scale = _open_loop(), [0.5, 1.0, 2.0]
    U = np.stack([np.stack([STEP * s, 0.1 * np.cos(T) * s]) for s in scale], axis=1)     # (2, 3, n_t)
    res = mr.batch_response(loop, T, np.zeros(loop.nstates), inputs=U)
    assert res.n_members == 3
    for m in range(3):
        ref = control.input_output_response(loop, T, U[:, m], 0)
        np.testing.assert_array_equal(res.signals["y"][0, m], ref.outputs[0])


@pytest.mark.parametrize("kwargs, match", [
    ({"inputs": np.zeros((3, len(T)))}, r"^inputs of shape \(3, 151\): the loop's 2 input\(s\) \(r, d\) over 151 "
                                        r"times take a number, \(2, 151\) or \(2, B, 151\) \(B members\)$"),
    ({"inputs": np.zeros(7)}, r"^inputs\[0\] of shape|^inputs of shape \(7,\)"),
    ({"inputs": np.full((2, len(T)), np.nan)}, r"^inputs: must be finite"),
    ({"inputs": "step"}, r"^inputs = 'step': must be an array of real numbers$"),
    ({"inputs": 0.0, "U": 0.0}, r"^inputs and U are the same argument"),
    ({"inputs": np.zeros((2, 4, len(T))), "initial_state": np.zeros((2, 2))},
     r"^inputs: 4 members, but initial_state has 2 columns$"),
])
def test_inputs_of_the_wrong_shape_are_refused_in_one_line(kwargs, match):
    loop = _open_loop()
    kwargs = {"initial_state": np.zeros(loop.nstates), **kwargs}
    with pytest.raises(ParameterError, match=match):
        mr.batch_response(loop, T, **kwargs)


def test_inputs_to_a_loop_without_any_are_refused():
    loop = _loop(DERIVATIVES[0][1])
    with pytest.raises(ParameterError, match=r"^inputs = 1\.0: the loop has no external inputs"):
        mr.batch_response(loop, T, np.zeros(2), inputs=1.0)


def test_an_algebraic_loop_of_python_control_blocks_is_refused_naming_them():
    a = control.ss([], [], [], [[2.0]], dt=DT, name="a", inputs="x", outputs="y")
    b = control.nlsys(None, lambda t, x, u, p: 0.5 * u, inputs="y", outputs="x", name="b", dt=DT)
    loop = control.interconnect([a, b], inplist=[], outlist=["y"], outputs=["y"])
    with pytest.raises(AlgebraicLoopError, match=r"^algebraic loop through direct-feedthrough blocks: a, b; break "
                                                 r"it with a block whose output does not read its input at once"):
        mr.batch_response(loop, T, np.zeros(0))


def test_an_exception_in_a_users_function_is_named_with_the_block_and_chained():
    def f(t, x, u, p):
        if t >= 0.05:
            raise ZeroDivisionError("the user's own")
        return [p["a"] * float(x[0]) + 3.0 * float(u[0])]
    # the sampled plant's update of the period from 0.04 s reaches t = 0.05 s within its RK4 sub-steps
    with pytest.raises(ParameterError, match=r"^block 'plant': its update function raised ZeroDivisionError at "
                                             r"t = 0\.04 s: the user's own$") as info:
        mr.batch_response(_loop(f), T, np.zeros(2))
    assert isinstance(info.value.__cause__, ZeroDivisionError)


def test_vectorized_refuses_a_block_with_its_own_kernel():
    block = mr.lowpass_block(0.01, 1, 0.002, name="lp")
    with pytest.raises(ParameterError, match=r"^vectorized: block 'lp' has its own mrcontrol kernel"):
        vectorized(block)


@pytest.mark.parametrize("value, shown", [
    (lambda u: np.array([1.0 + 2.0j]) * u, "array"),
    (lambda u: ["1.5"], r"\['1\.5'\]"),
    (lambda u: None, "None"),
])
def test_a_function_returning_anything_but_real_numbers_is_refused(value, shown):
    block = control.nlsys(None, lambda t, x, u, p: value(u), inputs="u", outputs="y", name="odd", dt=DT)
    src = control.nlsys(None, lambda t, x, u, p: np.ones(1), inputs=0, outputs="u", name="src", dt=DT)
    hold = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], dt=DT, name="hold", inputs="y", outputs="z")
    loop = control.interconnect([src, block, hold], inplist=[], outlist=["z"], outputs=["z"])
    with pytest.raises(ParameterError, match=r"^block 'odd': its output function returned " + shown):
        mr.batch_response(loop, T[:3], np.zeros(1))


def test_a_vectorised_function_that_changes_shape_later_is_refused_naming_the_block():
    f = lambda t, x, u, p: p["a"] * x + 3.0 * u if t < 0.05 else np.zeros(5)      # noqa: E731
    loop = _loop(f)
    vectorized(loop.syslist[3])
    # (the sampled plant's RK4 refuses it first: its derivative must have the state's shape)
    with pytest.raises(ParameterError, match=r"^block 'plant': its update function raised ValueError at t = 0\.04 s: "
                                             r"cannot reshape array of size 5 into shape \(1,2\)$"):
        mr.batch_response(loop, T, np.zeros((2, 2)))


def test_a_declared_static_block_that_changes_shape_later_is_refused_naming_the_block():
    odd = vectorized(control.nlsys(None, lambda t, x, u, p: u if t < 0.02 else np.zeros(3), inputs="u",
                                   outputs="y", name="odd", dt=DT))
    src = control.nlsys(None, lambda t, x, u, p: np.ones(1), inputs=0, outputs="u", name="src", dt=DT)
    hold = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], dt=DT, name="hold", inputs="y", outputs="z")
    loop = control.interconnect([src, odd, hold], inplist=[], outlist=["z"], outputs=["z"])
    with pytest.raises(ParameterError, match=r"^block 'odd': its output function returned float64 of shape \(3,\) "
                                             r"on 2 members at once at t = 0\.02 s; expected real numbers of shape "
                                             r"\(1, 2\) \(or declare mrcontrol\.vectorized\(odd, False\)\)$"):
        mr.batch_response(loop, T[:4], np.zeros((1, 2)))


def test_an_output_that_refuses_every_probe_point_is_read_as_direct():
    import math
    picky = control.nlsys(None, lambda t, x, u, p: [math.sqrt(u[0] - 10.0)], inputs="u", outputs="y", name="picky")
    assert nlsys_kernel(picky).direct == ("u",)
    clipped = control.nlsys(None, lambda t, x, u, p: [math.sqrt(max(u[0], 0.0))], inputs="u", outputs="y")
    assert nlsys_kernel(clipped).direct == ("u",)
