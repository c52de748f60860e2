"""The Python API at its edges: hostile arguments to the public functions of batch, simulation, compose,
diagram and scheduling, and users' own blocks (Kernels) that return the wrong thing, in both engines.

Each case is a correct result or a :class:`~mrcontrol.errors.MrcontrolError` whose message names what was
wrong; none is a raw ``IndexError``, ``StopIteration``, ``AttributeError`` or broadcasting error.
"""

import functools

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol import batch, scheduling
from mrcontrol import closed_loop as diagram_module
from mrcontrol import single_run as simulation
from mrcontrol.blocks.kernel import check_result
from mrcontrol.errors import AlgebraicLoopError, MrcontrolError, ParameterError, UnknownKeyError
from mrcontrol.limits import MAX_MEMBERS, MAX_STEPS

DT = 0.05
T = np.arange(5) * DT


# ---------------------------------------------------------------- a small closed loop with a user's block

def _source():
    return mr.Kernel(inputs=(), outputs=("r[0]",), params={"src.level": 1.0},
                     output=lambda t, x, u, p: np.full((1, 1), p["src.level"]) if np.ndim(p["src.level"]) == 0
                     else np.asarray(p["src.level"], dtype=float)[None, :])


def _lag(output=None, update=None, **kw):
    """A user's first-order lag y = s, s' = a s + (1 - a) u; ``output``/``update`` replace its functions."""
    return mr.Kernel(inputs=("u[0]",), outputs=("y[0]",), states=("s[0]",), direct=(),
                     output=output or (lambda t, x, u, p: x),
                     update=update or (lambda t, x, u, p: p["lag.a"] * x + (1.0 - p["lag.a"]) * u),
                     params=kw.pop("params", {"lag.a": 0.5}), **kw)


def _loop(kernel):
    blocks = [mr.io_block(_source(), name="src", dt=None), mr.io_block(kernel, name="lag", dt=DT)]
    return mr.ordered(control.interconnect(blocks, connections=[["lag.u[0]", "src.r[0]"]], inplist=[],
                                           outlist=["lag.y[0]"], outputs=["y[0]"], name="small", dt=DT))


@functools.cache
def _good_loop():
    return _loop(_lag())


@functools.cache
def _scenario_loop():
    sc = mr.Scenario().updated({"simulation.duration": 0.02})
    loop = mr.build_loop(sc)
    return sc, loop, mr.initial_state(sc, loop)


def _batch(kernel):
    return mr.batch_response(_loop(kernel), T, [0.0], params={"lag.a": [0.5, 0.6]})


def _python_control(kernel):
    return control.input_output_response(_loop(kernel), T, 0, [0.0])


# ---------------------------------------------------------------- a user's kernel returning the wrong thing

_SHAPE = r"^block 'lag': {fn} returned {what}; expected {want}: one row per {row}, one column per member"
_KIND = r"^block 'lag': {fn} returned {what}; expected real numbers, an array of shape \(1, {b}\)"

BAD_KERNELS = [
    # (id, the kernel's function and what it returns, message for the batched engine (B = 2), for python-control)
    ("output-extra-row", dict(output=lambda t, x, u, p: np.concatenate([x, x])),
     _SHAPE.format(fn="output", what=r"an array of shape \(2, 2\)", want=r"\(1, 2\) or \(1, 1\)", row="output"),
     _SHAPE.format(fn="output", what=r"an array of shape \(2, 1\)", want=r"\(1, 1\)", row="output")),
    ("output-no-row", dict(output=lambda t, x, u, p: x[:0]),
     _SHAPE.format(fn="output", what=r"an array of shape \(0, 2\)", want=r"\(1, 2\) or \(1, 1\)", row="output"),
     _SHAPE.format(fn="output", what=r"an array of shape \(0, 1\)", want=r"\(1, 1\)", row="output")),
    ("output-extra-column", dict(output=lambda t, x, u, p: np.concatenate([x, x], axis=1)),
     _SHAPE.format(fn="output", what=r"an array of shape \(1, 4\)", want=r"\(1, 2\) or \(1, 1\)", row="output"),
     _SHAPE.format(fn="output", what=r"an array of shape \(1, 2\)", want=r"\(1, 1\)", row="output")),
    ("output-1d", dict(output=lambda t, x, u, p: x[:, 0]),      # would give member 0's value to all
     _SHAPE.format(fn="output", what=r"an array of shape \(1,\)", want=r"\(1, 2\) or \(1, 1\)", row="output"),
     _SHAPE.format(fn="output", what=r"an array of shape \(1,\)", want=r"\(1, 1\)", row="output")),
    ("output-scalar", dict(output=lambda t, x, u, p: 0.0),
     _SHAPE.format(fn="output", what="a scalar", want=r"\(1, 2\) or \(1, 1\)", row="output"),
     _SHAPE.format(fn="output", what="a scalar", want=r"\(1, 1\)", row="output")),
    ("output-complex", dict(output=lambda t, x, u, p: x + 1j),      # its imaginary part would be dropped
     _KIND.format(fn="output", what="ndarray of dtype complex128", b=2),
     _KIND.format(fn="output", what="ndarray of dtype complex128", b=1)),
    ("output-none", dict(output=lambda t, x, u, p: None),           # would read as NaN
     _KIND.format(fn="output", what="None", b=2), _KIND.format(fn="output", what="None", b=1)),
    ("output-str", dict(output=lambda t, x, u, p: "y"),
     _KIND.format(fn="output", what="str", b=2), _KIND.format(fn="output", what="str", b=1)),
    ("update-extra-row", dict(update=lambda t, x, u, p: np.concatenate([x, x])),
     _SHAPE.format(fn="update", what=r"an array of shape \(2, 2\)", want=r"\(1, 2\) or \(1, 1\)", row="state"),
     _SHAPE.format(fn="update", what=r"an array of shape \(2, 1\)", want=r"\(1, 1\)", row="state")),
    ("update-no-row", dict(update=lambda t, x, u, p: x[:0]),
     _SHAPE.format(fn="update", what=r"an array of shape \(0, 2\)", want=r"\(1, 2\) or \(1, 1\)", row="state"),
     _SHAPE.format(fn="update", what=r"an array of shape \(0, 1\)", want=r"\(1, 1\)", row="state")),
    ("update-extra-column", dict(update=lambda t, x, u, p: np.concatenate([x, x], axis=1)),
     _SHAPE.format(fn="update", what=r"an array of shape \(1, 4\)", want=r"\(1, 2\) or \(1, 1\)", row="state"),
     _SHAPE.format(fn="update", what=r"an array of shape \(1, 2\)", want=r"\(1, 1\)", row="state")),
    ("update-scalar", dict(update=lambda t, x, u, p: 0.0),
     _SHAPE.format(fn="update", what="a scalar", want=r"\(1, 2\) or \(1, 1\)", row="state"),
     _SHAPE.format(fn="update", what="a scalar", want=r"\(1, 1\)", row="state")),
    ("update-complex", dict(update=lambda t, x, u, p: x + 1j),
     _KIND.format(fn="update", what="ndarray of dtype complex128", b=2),
     _KIND.format(fn="update", what="ndarray of dtype complex128", b=1)),
    ("update-none", dict(update=lambda t, x, u, p: None),
     _KIND.format(fn="update", what="None", b=2), _KIND.format(fn="update", what="None", b=1)),
    ("prepare-none", dict(prepare=lambda values: None),
     r"^Kernel\.prepare \('<lambda>', outputs y\[0\]\) returned None: it must return what output and update "
     r"read as p \(a missing return statement\?\)$",
     r"^Kernel\.prepare \('<lambda>', outputs y\[0\]\) returned None"),
]


@pytest.mark.parametrize("engine", ["batched", "python-control"])
@pytest.mark.parametrize("kw, batched, python_control", [c[1:] for c in BAD_KERNELS], ids=[c[0] for c in BAD_KERNELS])
def test_a_kernel_returning_the_wrong_thing_is_refused_in_both_engines(kw, batched, python_control, engine):
    kernel = _lag(**kw)
    run, pattern = (_batch, batched) if engine == "batched" else (_python_control, python_control)
    with pytest.raises(ParameterError, match=pattern):
        run(kernel)


@pytest.mark.parametrize("kw", [
    dict(output=lambda t, x, u, p: x.tolist()),                              # a list of lists
    dict(output=lambda t, x, u, p: (x * 0).astype(int)),                     # ints
    dict(output=lambda t, x, u, p: np.ones((1, 1)) * p["lag.a"] if np.ndim(p["lag.a"]) == 0
         else np.ones((1, 1))),                                              # one column for every member
    dict(update=lambda t, x, u, p: (p["lag.a"] * x + (1.0 - p["lag.a"]) * u).tolist()),
], ids=["list", "int", "one-column", "update-list"])
def test_results_that_are_real_arrays_of_the_right_shape_run_in_both_engines(kw):
    kernel = _lag(**kw)
    assert np.isfinite(_batch(kernel).signals["y"]).all()
    assert np.isfinite(_python_control(kernel).outputs).all()


def test_a_kernel_returning_nan_runs_and_its_outputs_are_nan_in_both_engines():
    kernel = _lag(output=lambda t, x, u, p: x * np.nan)
    assert np.isnan(_batch(kernel).signals["y"]).all()
    assert np.isnan(_python_control(kernel).outputs).all()


class _Own(Exception):
    pass


def _raise(*args):
    raise _Own("the user's own message")


@pytest.mark.parametrize("engine", ["batched", "python-control"])
@pytest.mark.parametrize("kw", [dict(output=_raise), dict(update=_raise), dict(prepare=_raise)],
                         ids=["output", "update", "prepare"])
def test_a_kernels_own_exception_propagates_unchanged(kw, engine):
    kernel = _lag(**kw)
    with pytest.raises(_Own, match="^the user's own message$"):
        (_batch if engine == "batched" else _python_control)(kernel)


def test_a_correct_user_kernel_agrees_between_the_engines_to_the_bit():
    loop = _good_loop()
    res = mr.batch_response(loop, T, [0.25], params={"lag.a": [0.5, 0.8], "src.level": [1.0, -2.0]})
    for i, (a, level) in enumerate([(0.5, 1.0), (0.8, -2.0)]):
        ref = control.input_output_response(loop, T, 0, [0.25], params={"lag.a": a, "src.level": level})
        np.testing.assert_array_equal(res.signals["y"][:, i], ref.outputs.reshape(1, -1))
        assert res.signals["y"][0, i, -1] != 0.25            # the lag moved


@pytest.mark.parametrize("make, pattern", [
    (lambda: mr.Kernel(inputs="u[0]", outputs=("y[0]",)), r"^Kernel\(inputs='u\[0\]'\): must be a tuple of labels"),
    (lambda: mr.Kernel(inputs=("u[0]",), outputs=(1,)), r"^Kernel\(outputs=\(1,\)\): every label must be a str"),
    (lambda: mr.Kernel(inputs=("u[0]",), outputs=("y[0]",), direct="u"),
     r"^Kernel\(direct='u'\): must be a tuple of labels \(str\), e\.g\. \('u',\), base names$"),
    (lambda: mr.Kernel(inputs=(), outputs=("y[0]",), output="x"),
     r"^Kernel\(output='x'\): must be a function or None$"),
    (lambda: mr.Kernel(inputs=(), outputs=("y[0]",), params=[("a", 1.0)]),
     r"^Kernel\(params=\[\('a', 1\.0\)\]\): must be a dict of parameter name \(str\)"),
    (lambda: mr.Kernel(inputs=(), outputs=("y[0]",), params={1: 1.0}),
     r"^Kernel\(params=\{1: 1\.0\}\): must be a dict"),
    (lambda: mr.Kernel(inputs=(), outputs=("y[0]",), states=("s[0]",), output=lambda t, x, u, p: x),
     r"^Kernel\(states=\('s\[0\]',\), update=None\): a block with states needs update"),
    (lambda: mr.io_block("kernel", name="k", dt=None), r"^io_block\(kernel=str\): expected a mrcontrol\.Kernel$"),
    (lambda: mr.io_block(mr.Kernel(inputs=(), outputs=("y[0]",)), name="k", dt=None),
     r"^io_block: the kernel of 'k' has output=None"),
], ids=["str-inputs", "int-label", "str-direct", "str-output", "list-params", "int-param-name", "states-no-update",
        "io-block-str", "io-block-no-output"])
def test_a_kernel_that_cannot_run_is_refused_when_made(make, pattern):
    with pytest.raises(ParameterError, match=pattern):
        make()


def test_check_result_takes_lists_and_ints_as_floats():
    out = check_result([[1, 2]], "gain", "output", 1, 2)
    assert out.dtype == np.float64 and out.tolist() == [[1.0, 2.0]]


# ---------------------------------------------------------------- the public functions at their edges

def _sc():
    return _scenario_loop()[0]


def _sl():
    return _scenario_loop()[1]


def _x0():
    return _scenario_loop()[2]


def _times():
    return _sc().simulation.times


def _open_loop():
    return control.interconnect([mr.error_block(1)], inplist=["err.p_d[0]", "err.p[0]"], outlist=["err.e[0]"], dt=DT)


def _algebraic_loop():
    def block(i, o, name):
        return mr.io_block(mr.Kernel(inputs=(i,), outputs=(o,), output=lambda t, x, u, p: u), name=name, dt=None)
    return control.interconnect([block("a", "b", "g1"), block("b", "a", "g2")], connections=[["g1.a", "g2.a"],
                                ["g2.b", "g1.b"]], inplist=[], outlist=["g1.b"], outputs=["b"], dt=DT)


def _br(**kw):
    args = dict(loop=_sl(), timepts=_times(), initial_state=_x0())
    args.update(kw)
    return mr.batch_response(**args)


NOT_A_LOOP = r"^loop = {}: expected a control\.InterconnectedSystem"
NOT_A_SCENARIO = r"^{}\(scenario={}\): must be a Scenario \(read a TOML file with mrcontrol\.load_scenario first\)$"

CASES = [
    # the defects of the issue
    ("params-empty-list", lambda: _br(params={"bead.radius": []}), ParameterError,
     r"^params\['bead\.radius'\] = \[\]: an empty per-member list; give one value per member"),
    ("params-empty-list-of-dicts", lambda: _br(params=[]), ParameterError, r"^params: 0 members \(an empty list\)"),
    ("x0-no-columns", lambda: _br(initial_state=np.zeros((11, 0))), ParameterError,
     r"^initial_state of shape \(11, 0\): no members; give at least one column$"),
    ("x0-empty", lambda: _br(initial_state=[]), ParameterError,
     r"^initial_state of shape \(0,\): must be \(11,\) or \(11, B\)"),
    ("record-empty", lambda: _br(record=[]), ParameterError, r"^record = \[\]: names no signal"),
    ("batch-response-str", lambda: mr.batch_response("loop", _times(), _x0()), ParameterError,
     NOT_A_LOOP.format("str")),
    ("batch-response-none", lambda: mr.batch_response(None, _times(), _x0()), ParameterError,
     NOT_A_LOOP.format("NoneType")),
    ("loop-response-dict", lambda: mr.loop_response({}, _times(), _x0()), ParameterError, NOT_A_LOOP.format("dict")),
    ("simulate-str", lambda: mr.simulate("x.toml"), ParameterError,
     r"^simulate\(scenario='x\.toml'\): must be a Scenario"),
    ("build-loop-str", lambda: mr.build_loop("x"), ParameterError, NOT_A_SCENARIO.format("build_loop", "'x'")),
    ("build-loop-int", lambda: mr.build_loop(3), ParameterError, NOT_A_SCENARIO.format("build_loop", "3")),
    ("build-blocks-str", lambda: mr.build_blocks("x"), ParameterError, NOT_A_SCENARIO.format("build_blocks", "'x'")),
    ("diagram-str", lambda: mr.diagram("x"), ParameterError, NOT_A_LOOP.format("str")),
    ("insert-block-str", lambda: mr.insert_block("x", mr.error_block(1), "sat.u_sat", "plant.u"), ParameterError,
     NOT_A_LOOP.format("str")),
    ("replace-block-str", lambda: mr.replace_block("x", mr.error_block(1)), ParameterError, NOT_A_LOOP.format("str")),
    ("ordered-str", lambda: mr.ordered("x"), ParameterError,
     r"^loop = str: expected a nonlinear control\.InterconnectedSystem"),
    ("initial-state-loop-str", lambda: mr.initial_state(_sc(), "x"), ParameterError,
     r"^initial_state\(loop='x'\): must be a control\.InterconnectedSystem"),
    ("initial-state-scenario-str", lambda: mr.initial_state("x", _sl()), ParameterError,
     NOT_A_SCENARIO.format("initial_state", "'x'")),
    ("simulate-batch-str-in-list", lambda: mr.simulate_batch(["a"]), ParameterError,
     r"^scenarios\[0\] = 'a': must be a Scenario"),
    ("simulate-batch-empty", lambda: mr.simulate_batch([]), ParameterError, r"^scenarios = \[\]: need at least one"),
    ("simulate-batch-dict", lambda: mr.simulate_batch({}), ParameterError,
     r"^scenarios = \{\}: must be a Scenario or a list of them$"),
    ("scenario-params-str", lambda: mr.scenario_params("x", ["controller.Gbar"]), ParameterError,
     NOT_A_SCENARIO.format("scenario_params", "'x'")),
    # beyond: loops, times, initial states, parameters, records
    ("open-loop-inputs", lambda: mr.batch_response(_open_loop(), T, np.zeros(0), inputs=np.zeros(3)), ParameterError,
     r"^inputs of shape \(3,\): the loop's 2 input\(s\) \(u\[0\], u\[1\]\) over \d+ times take a "
     r"number, \(2, \d+\) or \(2, B, \d+\) \(B members\)$"),
    ("algebraic-loop", lambda: mr.batch_response(_algebraic_loop(), T, np.zeros(0)), AlgebraicLoopError,
     r"^algebraic loop through direct-feedthrough blocks: g1, g2; break it with a block whose output does not "
     r"read its input at once \(a state, such as a unit delay\)$"),
    ("timepts-str", lambda: _br(timepts="abc"), ParameterError, r"^timepts = 'abc': must be an array of real numbers$"),
    ("timepts-generator", lambda: _br(timepts=(t for t in [0.0, 0.002])), ParameterError,
     r"^timepts = <generator .*: must be an array of real numbers$"),
    ("timepts-0d", lambda: _br(timepts=np.array(0.0)), ParameterError,
     r"^timepts: must be a non-empty 1-D array of finite times, got shape \(\)$"),
    ("timepts-empty", lambda: _br(timepts=[]), ParameterError, r"got shape \(0,\)$"),
    ("timepts-nan", lambda: _br(timepts=[0.0, np.nan]), ParameterError, r"of finite times, got shape \(2,\)$"),
    ("timepts-inf", lambda: _br(timepts=[0.0, np.inf]), ParameterError, r"of finite times, got shape \(2,\)$"),
    ("timepts-decreasing", lambda: _br(timepts=_times()[::-1]), ParameterError,
     r"^timepts: must be spaced by the loop's period dt = 0\.002 s$"),
    ("timepts-not-uniform", lambda: _br(timepts=[0.0, 0.002, 0.005]), ParameterError, r"spaced by the loop's period"),
    ("timepts-not-dt", lambda: _br(timepts=[0.0, 0.003]), ParameterError, r"spaced by the loop's period"),
    ("timepts-too-many", lambda: _br(timepts=np.arange(MAX_STEPS + 2) * 0.002), ParameterError,
     rf"^timepts: {MAX_STEPS + 2} samples; at most {MAX_STEPS + 1} \(mrcontrol\.limits\.MAX_STEPS periods\)$"),
    ("timepts-complex", lambda: _br(timepts=_times() + 0j), ParameterError, r"must be an array of real numbers"),
    ("x0-str", lambda: _br(initial_state="abc"), ParameterError, r"^initial_state = 'abc': must be an array of real"),
    ("x0-none", lambda: _br(initial_state=None), ParameterError, r"^initial_state = None: must be an array of real"),
    ("x0-short", lambda: _br(initial_state=_x0()[:-1]), ParameterError, r"^initial_state of shape \(10,\): must be"),
    ("x0-3d", lambda: _br(initial_state=_x0()[:, None, None]), ParameterError, r"of shape \(11, 1, 1\): must be"),
    ("x0-nan", lambda: _br(initial_state=_x0() * np.nan), ParameterError, r"^initial_state: must be finite, got"),
    ("x0-complex", lambda: _br(initial_state=_x0() + 1j), ParameterError, r"^initial_state = .*: must be an array of"),
    ("x0-too-many-members", lambda: _br(initial_state=np.broadcast_to(_x0()[:, None], (11, 10**7))), ParameterError,
     rf"^initial_state: 10000000 members; at most {MAX_MEMBERS} in one batch \(mrcontrol\.limits\.MAX_MEMBERS\)"),
    ("params-too-many-members", lambda: _br(params={"controller.Gbar": np.full(10**7, 1e-3)}), ParameterError,
     rf"^params\['controller\.Gbar'\]: 10000000 members; at most {MAX_MEMBERS} in one batch"),
    ("params-generator-too-many", lambda: _br(params=({} for _ in range(10**7))), ParameterError,
     rf"^params: {MAX_MEMBERS + 1} members; at most {MAX_MEMBERS} in one batch"),
    ("batch-too-large", lambda: _br(timepts=np.arange(10**5) * 0.002,
                                    initial_state=np.broadcast_to(_x0()[:, None], (11, 10**5))), ParameterError,
     r"^batch of 100000 members × 100000 samples × 7 recorded rows: needs about 521\.5 GiB \(limit 4 GiB"),
    ("params-unknown", lambda: _br(params={"controller.Gbr": 1e-3}), UnknownKeyError,
     r"^params: unknown parameter 'controller\.Gbr' \(did you mean 'controller\.Gbar'"),
    ("params-unequal-lists", lambda: _br(params={"controller.Gbar": [1e-3, 2e-3], "controller.Ktsm": [1.0]}),
     ParameterError, r"^params: per-member lists of different lengths, \[1, 2\]"),
    ("params-strings", lambda: _br(params={"controller.Gbar": ["a", "b"]}), ParameterError,
     r"^controller\.Gbar = 'a': must be a real number$"),
    ("params-none", lambda: _br(params={"controller.Gbar": None}), ParameterError, r"^controller\.Gbar = None"),
    ("params-0d-array", lambda: _br(params={"controller.Gbar": np.array(1e-3)}), ParameterError,
     r"^controller\.Gbar = array\(0\.001\): must be a real number$"),          # as python-control's params
    ("params-bool", lambda: _br(params=True), ParameterError, r"^params = True: must be a dict or a list of dicts"),
    ("params-list-of-lists", lambda: _br(params=[[1]]), ParameterError, r"^params\[0\] = \[1\]: must be a dict"),
    ("record-str", lambda: _br(record="p"), ParameterError, r"^record = 'p': must be a list of signal names"),
    ("record-none-in-list", lambda: _br(record=[None]), ParameterError, r"^record = \[None\]: must be a list of"),
    ("record-dict", lambda: _br(record={"p": 1}), ParameterError, r"^record = \{'p': 1\}: must be a list of signal"),
    ("record-unknown", lambda: _br(record=["zz"]), ParameterError, r"^record: 'zz' is not an output of the loop$"),
    ("simulate-batch-too-many", lambda: mr.simulate_batch([_sc()] * (MAX_MEMBERS + 5)), ParameterError,
     rf"^scenarios: {MAX_MEMBERS + 1} members; at most {MAX_MEMBERS} in one batch"),
    ("simulate-batch-too-large", lambda: mr.simulate_batch([mr.Scenario()] * 10**5), ParameterError,
     r"^batch of 100000 members × 2501 samples × 3 recorded rows: needs about 5\.59 GiB"),
    ("simulate-batch-record-none", lambda: mr.simulate_batch([_sc()], record=None), ParameterError,
     r"^record = None: must be a list of signal names, e\.g\. \['p'\]$"),
    ("simulate-engine", lambda: mr.simulate(_sc(), engine="fast"), ParameterError,
     r"^simulate\(engine='fast'\): must be one of 'batched', 'python-control', 'compiled'$"),
    ("simulate-engine-list", lambda: mr.simulate(_sc(), engine=["batched"]), ParameterError, r"^simulate\(engine="),
    ("simulate-bool", lambda: mr.simulate(True), ParameterError, r"^simulate\(scenario=True\): must be a Scenario"),
    # the runner's own functions
    ("plan-none", lambda: batch.plan(None), ParameterError, NOT_A_LOOP.format("NoneType")),
    ("plan-kernels-list", lambda: batch.plan(_sl(), kernels=[1]), ParameterError,
     r"^kernels = \[1\]: must be a dict of subsystem name → mrcontrol\.Kernel$"),
    ("plan-kernel-str", lambda: batch.plan(_sl(), kernels={"ctrl": "x"}), ParameterError,
     r"^kernel of 'ctrl' = 'x': must be a mrcontrol\.Kernel with an output function$"),
    ("run-kernels-not-a-plan", lambda: batch.run_kernels("x", _x0()[:, None], _times()), ParameterError,
     r"^run_kernels\(plan_=str\): expected a Plan"),
    ("run-kernels-1d-x0", lambda: batch.run_kernels(batch.plan(_sl()), _x0(), _times()), ParameterError,
     r"^initial_state of shape \(11,\): must be \(11, B\)"),
    ("run-kernels-params-dict", lambda: batch.run_kernels(batch.plan(_sl()), _x0()[:, None], _times(), params={}),
     ParameterError, r"^params = \{\}: must be a list of dicts, one per member$"),
    ("run-kernels-record-empty", lambda: batch.run_kernels(batch.plan(_sl()), _x0()[:, None], _times(), record=[]),
     ParameterError, r"^record = \[\]: names no signal"),
    ("check-params-none", lambda: batch.check_params(None, {}), ParameterError, r"^check_params\(known=None\)"),
    ("check-params-list", lambda: batch.check_params({"a": 1}, ["a"]), ParameterError,
     r"^params = \['a'\]: must be a dict"),
    # simulation
    ("signal-none", lambda: mr.signal(None, "p"), ParameterError, r"^signal\(response=NoneType\): must be a control"),
    ("signal-name-int", lambda: mr.signal(mr.simulate(_sc()).response, 3), ParameterError,
     r"^signal\(name=3\): must be an output's base name"),
    ("scenario-metrics-empty", lambda: simulation.scenario_metrics([], _times(), 0, 0, 0), ParameterError,
     r"^scenario_metrics\(scenarios=list\): must be a Scenario or a non-empty list of them$"),
    ("scenario-metrics-str", lambda: simulation.scenario_metrics("x", _times(), 0, 0, 0), ParameterError,
     r"^scenario_metrics\(scenarios=str\)"),
    ("finite-part-none", lambda: simulation.finite_part(None), ParameterError, r"^finite_part\(response=NoneType\)"),
    ("response-data-none", lambda: simulation.response_data(None, _times(), 0, 0), ParameterError,
     r"^response_data\(loop=NoneType\): must be a control\.InputOutputSystem$"),
    ("run-summary-empty", lambda: simulation.run_summary({}, _sc(), 3), ParameterError,
     r"^run_summary: needs a run's metrics \(missing peak_abs_error_mm, max_abs_u, wall_contact, diverged\)"),
    # diagram
    ("initial-state-extra-str", lambda: mr.initial_state(_sc(), _sl(), extra="x"), ParameterError,
     r"^initial_state\(extra='x'\): must be a dict of block name → its state$"),
    ("initial-state-extra-unknown", lambda: mr.initial_state(_sc(), _sl(), extra={"coil": [0.0]}), ParameterError,
     r"^initial_state: extra names 'coil', not a block of the loop; its blocks are traj, flow"),
    ("initial-state-extra-strs", lambda: mr.initial_state(_sc(), _sl(), extra={"ctrl": ["a"] * 7}), ParameterError,
     r"^initial_state: extra\['ctrl'\] = \['a', .*: must be finite real numbers$"),
    ("initial-state-extra-nan", lambda: mr.initial_state(_sc(), _sl(), extra={"plant": [np.nan, 0.0]}),
     ParameterError, r"^initial_state: extra\['plant'\] = \[nan, 0\.0\]: must be finite real numbers$"),
    ("scenario-params-names-none", lambda: mr.scenario_params(_sc(), None), ParameterError,
     r"^scenario_params\(names=None\): must be a list of parameter names"),
    ("scenario-params-name-list", lambda: mr.scenario_params(_sc(), [["a"]]), ParameterError,
     r"^scenario_params: parameter name \['a'\] must be a str"),
    ("loop-outputs-str", lambda: diagram_module.loop_outputs("x"), ParameterError,
     NOT_A_SCENARIO.format("loop_outputs", "'x'")),
    ("rest-acceleration-str", lambda: diagram_module.rest_acceleration("x"), ParameterError,
     NOT_A_SCENARIO.format("rest_acceleration", "'x'")),
    ("error-block-zero-axes", lambda: mr.error_block(0), ParameterError, r"^n_axes = 0: must be >= 1$"),
    ("error-block-str", lambda: mr.error_block("x"), ParameterError, r"^n_axes = 'x': must be an integer$"),
    # scheduling
    ("direct-inputs-str", lambda: scheduling.direct_inputs("x"), ParameterError,
     r"^direct_inputs\(sys=str\): must be a control\.InputOutputSystem$"),
    ("output-owners-past-the-end", lambda: scheduling.output_owners([slice(0, 5)], 2), ParameterError,
     r"^output_owners: block 0's rows slice\(0, 5, None\) are not a slice within the 2 outputs$"),
    ("feedthrough-order-wrong-map", lambda: scheduling.feedthrough_order([[0]], [slice(0, 1)], [slice(0, 1)],
                                                                         np.zeros((3, 1)), ["a"]),
     ParameterError, r"^feedthrough_order: 1 direct lists, 1 input slices, 1 output slices and 1 names, and a "
                     r"connect_map of shape \(3, 1\)"),
    ("signal-layout-none", lambda: scheduling.signal_layout(None, None), ParameterError,
     r"^signal_layout: give per block its output rows"),
]


@pytest.mark.parametrize("call, error, pattern", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_arguments_are_refused_by_name(call, error, pattern):
    with pytest.raises(error, match=pattern) as info:
        call()
    assert isinstance(info.value, MrcontrolError)


@pytest.mark.parametrize("call, check", [
    # record=[] in simulate_batch: honoured; p, p_d and u_sat are always kept for the metrics
    (lambda: mr.simulate_batch([_sc()], record=[]), lambda r: sorted(r.signals) == ["p", "p_d", "u_sat"]),
    # a single time point: the outputs at that time
    (lambda: _br(timepts=[0.0]), lambda r: r.signals["p"].shape == (1, 1, 1)),
    # a start that is not 0, spaced by dt: as python-control runs it
    (lambda: _br(timepts=_times() + 0.001), lambda r: r.time[0] == 0.001),
    # a generator of member dicts
    (lambda: _br(params=({"controller.Gbar": g} for g in (1e-3, 2e-3))), lambda r: r.n_members == 2),
    # a generator of record names, a name twice
    (lambda: _br(record=(s for s in ["p"])), lambda r: list(r.signals) == ["p"]),
    (lambda: _br(record=["p", "p"]), lambda r: list(r.signals) == ["p"]),
], ids=["simulate-batch-record-empty", "one-time-point", "offset-start", "params-generator",
        "record-generator", "record-twice"])
def test_edge_arguments_that_mean_something_give_a_correct_result(call, check):
    assert check(call())


def test_a_single_time_point_agrees_with_the_first_sample_of_a_longer_run():
    one, many = _br(timepts=[0.0]), _br()
    np.testing.assert_array_equal(one.signals["p"][..., 0], many.signals["p"][..., 0])
