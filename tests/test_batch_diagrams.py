"""The general diagram branches of the batched runner, on small hand-made kernel diagrams (issue 11).

The Fig. 3-1 loop connects every input to one output with gain 1 and reads its loop outputs straight
from subsystem outputs, so it never exercises the other branches of :func:`mrcontrol.batch.plan` /
:func:`mrcontrol.batch.run_kernels`: a connection gain other than 1, an input summed from two sources,
a loop output read from a subsystem *input*, a loop output with a gain, and a loop output summing two
signals. Each diagram here is built from kernel-backed blocks (a discrete two-state block and static
``dt=None`` blocks) wired with ``control.interconnect``, run by ``control.input_output_response`` and
by the batched runner, and compared to 1e-12.

Each test also checks that the feature under test moves the result by far more than that tolerance
(a gain of 2.5 against a gain of 1, a sum against either single source, a gained output against the
ungained one), so a runner that dropped gains, took one source of a sum, or zeroed the general
output-map path would fail.
"""

import control
import numpy as np
import pytest

from mrcontrol.batch import plan, run_kernels
from mrcontrol.blocks.kernel import Kernel, io_block
from mrcontrol.records import signal_gather

DT = 0.01
T = np.arange(60) * DT
TOL = 1e-12
MOVES = 1e-3     # the smallest change a feature must make to some output, 1e9 times the tolerance


def _dyn(name, r, theta, b, c=(1.0, 0.5), inp="w", out="y"):
    """Discrete block, no feedthrough: a damped rotation of (x0, x1) by ``theta`` (radius ``r``)
    driven by ``b * w`` on x0; output ``c0 x0 + c1 x1``."""
    ca, sa = r * np.cos(theta), r * np.sin(theta)

    def output(t, x, u, p=None):
        return c[0] * x[0:1] + c[1] * x[1:2]

    def update(t, x, u, p=None):
        return np.concatenate([ca * x[0:1] - sa * x[1:2] + b * u[0:1], sa * x[0:1] + ca * x[1:2]])

    k = Kernel(inputs=(f"{inp}[0]",), outputs=(f"{out}[0]",), states=("x0", "x1"),
               output=output, update=update, direct=())
    return io_block(k, name=name, dt=DT)


def _static(name, f, inp="v", out="z"):
    """Static block (``dt=None``) ``z = f(v)``, direct feedthrough."""
    k = Kernel(inputs=(f"{inp}[0]",), outputs=(f"{out}[0]",), output=lambda t, x, u, p: f(u))
    return io_block(k, name=name, dt=None)


def _sat(v):
    return 1.5 * np.sin(v) + 0.1 * v


def _both(sys, x0):
    """(input_output_response outputs (n_out, n_t), runner outputs (n_out, n_t)) for one member."""
    x0 = np.asarray(x0, dtype=float)
    resp = control.input_output_response(sys, T, 0, x0)
    out = run_kernels(plan(sys), x0[:, None], T)
    bases = list(dict.fromkeys(lab.split("[")[0] for lab in sys.output_labels))
    bat = np.concatenate([out[b][:, 0] for b in bases])
    return np.atleast_2d(resp.outputs), bat


def _check_equal(sys, x0):
    ref, bat = _both(sys, x0)
    assert ref.shape == bat.shape
    assert np.all(np.isfinite(ref))
    np.testing.assert_allclose(bat, ref, rtol=0, atol=TOL)
    return ref


def _differ(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


# --------------------------------------------------------------------------------------------------
# A connection gain other than 1
# --------------------------------------------------------------------------------------------------

# python-control 0.10.2 takes a gain as ("sys", "sig", gain) or (sys_index, sig_index, gain); the dotted
# form ("sys.sig", gain) is refused ("couldn't find system 'a.y'").
X0_GAIN = [0.4, -0.2]


def _gain_diagram(gain, form):
    a = _dyn("a", 0.97, 0.3, 0.2)
    s = _static("s", _sat)
    spec = {"named": ("a", "y", gain), "indexed": (0, 0, gain)}[form]
    return control.interconnect([a, s], connections=[["s.v", spec], ["a.w", "s.z"]], inplist=[],
                                outlist=["a.y", "s.z", "s.v"], outputs=["ay", "sz", "sv"])


@pytest.mark.parametrize("form", ["named", "indexed"])
def test_a_connection_gain_is_applied(form):
    sys = _gain_diagram(2.5, form)
    p = plan(sys)
    cm = np.asarray(sys.connect_map)
    assert 2.5 in cm                                        # python-control took the gain
    s_rec = next(r for r in p.blocks if r.name == "s")
    assert isinstance(s_rec.gather, tuple)                  # the runner's gain branch
    ref = _check_equal(sys, X0_GAIN)
    np.testing.assert_allclose(ref[2], 2.5 * ref[0], rtol=0, atol=TOL)   # s.v = 2.5 a.y
    # The gain matters: the same diagram with gain 1 (what a runner that dropped gains computes).
    ref_1 = _check_equal(_gain_diagram(1.0, form), X0_GAIN)
    assert _differ(ref[:2], ref_1[:2]) > MOVES


def test_a_negative_connection_gain_is_applied():
    a = _dyn("a", 0.97, 0.3, 0.2)
    s = _static("s", _sat)
    sys = control.interconnect([a, s], connections=[["s.v", "-a.y"], ["a.w", ("s", "z", 0.7)]],
                               inplist=[], outlist=["a.y", "s.z"], outputs=["ay", "sz"])
    ref = _check_equal(sys, X0_GAIN)
    ref_1 = _check_equal(_gain_diagram(1.0, "named"), X0_GAIN)
    assert _differ(ref, ref_1[:2]) > MOVES


def test_gains_on_permuted_vector_connections():
    # A two-axis static block whose inputs read a two-output block crosswise, one row with a gain and
    # one without, and a second block reading them permuted with gain 1 (the index-array branch).
    def dyn2(name):
        def output(t, x, u, p=None):
            return np.concatenate([x[0:1] + 0.3 * x[1:2], x[1:2] - 0.2 * x[0:1]])

        def update(t, x, u, p=None):
            return np.concatenate([0.9 * x[0:1] - 0.3 * x[1:2] + 0.1 * u[0:1],
                                   0.3 * x[0:1] + 0.9 * x[1:2] + 0.2 * u[1:2]])

        return io_block(Kernel(inputs=("w[0]", "w[1]"), outputs=("y[0]", "y[1]"), states=("x0", "x1"),
                               output=output, update=update, direct=()), name=name, dt=DT)

    def static2(name):
        return io_block(Kernel(inputs=("v[0]", "v[1]"), outputs=("z[0]", "z[1]"),
                               output=lambda t, x, u, p: np.concatenate([_sat(u[0:1]), u[1:2] - 0.5 * u[0:1]])),
                        name=name, dt=None)

    def build(g):
        return control.interconnect(
            [dyn2("a"), static2("s")],
            connections=[["s.v[0]", ("a", "y[1]", g)], ["s.v[1]", "a.y[0]"], ["a.w[0]", "s.z[1]"],
                         ["a.w[1]", "s.z[0]"]],
            inplist=[], outlist=["a.y", "s.z"], outputs=["ay[0]", "ay[1]", "sz[0]", "sz[1]"])

    x0 = [0.5, -0.4]
    ref = _check_equal(build(-3.0), x0)
    assert _differ(ref, _check_equal(build(1.0), x0)) > MOVES
    # With gain 1 the crosswise reads are an index array, not a slice.
    s_rec = next(r for r in plan(build(1.0)).blocks if r.name == "s")
    assert isinstance(s_rec.gather, np.ndarray) and s_rec.gather.tolist() == [1, 0]


# --------------------------------------------------------------------------------------------------
# An input summed from two sources
# --------------------------------------------------------------------------------------------------

X0_SUM = [0.3, 0.1, -0.5, 0.2]


def _sum_diagram(sources):
    a = _dyn("a", 0.96, 0.25, 0.3)
    b = _dyn("b", 0.93, -0.6, -0.4, c=(0.2, 1.0))
    s = _static("s", _sat)
    return control.interconnect([a, b, s], connections=[["s.v", *sources], ["a.w", "s.z"],
                                                        ["b.w", ("s", "z", 0.5)]],
                                inplist=[], outlist=["a.y", "b.y", "s.z", "s.v"],
                                outputs=["ay", "by", "sz", "sv"])


@pytest.mark.parametrize("sources", [("a.y", "b.y"), ("a.y", ("b", "y", -1.75))],
                         ids=["plain", "with-gain"])
def test_an_input_summed_from_two_sources(sources):
    sys = _sum_diagram(sources)
    s_rec = next(r for r in plan(sys).blocks if r.name == "s")
    assert s_rec.gather is None                              # the runner's fixed-order-sum branch
    ref = _check_equal(sys, X0_SUM)
    g = 1.0 if isinstance(sources[1], str) else sources[1][2]
    np.testing.assert_allclose(ref[3], ref[0] + g * ref[1], rtol=0, atol=TOL)   # s.v = a.y + g b.y
    # Both sources matter: the sum differs from either one alone, and from the other sign.
    assert np.max(np.abs(ref[0])) > MOVES and np.max(np.abs(ref[1])) > MOVES
    for other in (("a.y",), (sources[1],), ("a.y", ("b", "y", -g))):
        assert _differ(ref[:3], _check_equal(_sum_diagram(other), X0_SUM)[:3]) > MOVES


# --------------------------------------------------------------------------------------------------
# Loop outputs: a subsystem input, a gain, a sum
# --------------------------------------------------------------------------------------------------

def _output_diagram(outlist, outputs):
    a = _dyn("a", 0.96, 0.25, 0.3)
    b = _dyn("b", 0.93, -0.6, -0.4, c=(0.2, 1.0))
    s = _static("s", _sat)
    return control.interconnect([a, b, s], connections=[["s.v", "a.y", ("b", "y", 0.8)], ["a.w", "s.z"],
                                                        ["b.w", "s.z"]],
                                inplist=[], outlist=outlist, outputs=outputs)


def _runner_output_path(sys):
    """Whether run_kernels reads this diagram's loop outputs through the general [Y; U] product."""
    omap = np.asarray(sys.output_map)
    n_y = sum(s.noutputs for s in sys.syslist)
    return bool(np.any(omap[:, n_y:])) or np.any(np.count_nonzero(omap, axis=1) != 1)


@pytest.mark.parametrize("outlist, outputs, general", [
    (["s.v"], ["sv"], True),                                          # a subsystem input only
    (["a.y", "s.v", "b.w"], ["ay", "sv", "bw"], True),                # outputs and inputs mixed
    ([("s", "v", -2.5)], ["sv"], True),                               # a subsystem input with a gain
    ([("a", "y", 3.0), "s.z"], ["ay", "sz"], False),                  # an output with a gain
    ([["a.y", ("b", "y", -0.6)]], ["ab"], True),                      # a loop output summing two
    ([["a.y", "s.v"]], ["as"], True),                                 # an output plus an input
], ids=["input", "mixed", "input-gain", "output-gain", "output-sum", "output-plus-input"])
def test_loop_outputs_from_inputs_gains_and_sums(outlist, outputs, general, request):
    x0 = X0_SUM
    sys = _output_diagram(outlist, outputs)
    assert _runner_output_path(sys) == general
    ref = _check_equal(sys, x0)
    # What the output map should produce, from the plain outputs and inputs of the same diagram.
    base = _check_equal(_output_diagram(["a.y", "b.y", "s.z", "s.v", "b.w"], ["ay", "by", "sz", "sv", "bw"]), x0)
    ay, by, sz, sv, bw = base
    expected = {"input": [sv], "mixed": [ay, sv, bw], "input-gain": [-2.5 * sv],
                "output-gain": [3.0 * ay, sz], "output-sum": [ay - 0.6 * by], "output-plus-input": [ay + sv]}
    key = request.node.callspec.id
    np.testing.assert_allclose(ref, np.array(expected[key]), rtol=0, atol=TOL)
    # A zeroed (or ungained) output path would be caught: each output moves by far more than TOL,
    # and a gained output differs from the ungained signal.
    assert np.all(np.max(np.abs(ref), axis=1) > MOVES)
    if key == "input-gain":
        assert _differ(ref[0], sv) > MOVES
    if key == "output-gain":
        assert _differ(ref[0], ay) > MOVES
    if key == "output-sum":
        assert _differ(ref[0], ay) > MOVES and _differ(ref[0], -0.6 * by) > MOVES
    if key == "output-plus-input":
        assert _differ(ref[0], ay) > MOVES and _differ(ref[0], sv) > MOVES


# --------------------------------------------------------------------------------------------------
# A batch of members: each column is its own input_output_response run
# --------------------------------------------------------------------------------------------------

def test_a_batch_of_three_members_each_equals_its_own_run():
    sys = _output_diagram([("a", "y", 3.0), "s.v", [("b", "y", -0.6), "s.z"], ("b", "w", 1.5)],
                          ["ay3", "sv", "bsum", "bw"])
    x0s = np.array([[0.3, 0.1, -0.5, 0.2], [-0.6, 0.4, 0.1, 0.0], [0.05, -0.3, 0.7, -0.4]]).T
    out = run_kernels(plan(sys), x0s, T)
    refs = []
    for i in range(3):
        resp = control.input_output_response(sys, T, 0, x0s[:, i])
        refs.append(resp.outputs)
        for j, lab in enumerate(sys.output_labels):
            np.testing.assert_allclose(out[lab][0, i], resp.outputs[j], rtol=0, atol=TOL)
    # The members really differ from each other (a runner that broadcast one column would fail).
    assert _differ(refs[0], refs[1]) > MOVES and _differ(refs[1], refs[2]) > MOVES
    assert _differ(refs[0], refs[2]) > MOVES


# --------------------------------------------------------------------------------------------------
# How a map's rows are read (signal_gather), and what the reading guarantees
# --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("rows, want", [
    ([[1, 0, 0], [0, 1, 0]], slice(0, 2)),                      # contiguous, gain 1: a slice (a view)
    ([[0, 0, 1, 0], [0, 0, 0, 1]], slice(2, 4)),
    ([[0, 0, 0, 1]], slice(3, 4)),
    ([[0, 0, 1], [0, 1, 0]], [2, 1]),                           # permuted: an index array
    ([[0, 1, 0, 0], [0, 0, 0, 1]], [1, 3]),                     # increasing with a gap
    ([[0, 1, 0], [0, 1, 0]], [1, 1]),                           # one source read twice
    ([[0, 2.5, 0], [0, 0, 1]], ([1, 2], [[2.5], [1.0]])),       # a gain: rows and gains
    ([[0, 0, -1.0]], ([2], [[-1.0]])),
    ([[1, 1, 0]], None),                                        # a sum: the general product
    ([[1, 0, 0], [0, 0, 0]], None),                             # an unconnected input
    (np.zeros((0, 3)), None),                                   # a block without inputs
])
def test_gather_reads_rows_by_slice_index_or_gain(rows, want):
    got = signal_gather(np.asarray(rows, dtype=float))
    if want is None or isinstance(want, slice):
        assert got == want
    elif isinstance(want, tuple):
        assert isinstance(got, tuple)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
    else:
        assert isinstance(got, np.ndarray) and got.tolist() == want


def _hold3():
    """Discrete block without inputs that holds its three states as its outputs."""
    k = Kernel(inputs=(), outputs=("y[0]", "y[1]", "y[2]"), states=("x0", "x1", "x2"),
               output=lambda t, x, u, p: x, update=lambda t, x, u, p: x, direct=())
    return io_block(k, name="a", dt=DT)


def _double():
    k = Kernel(inputs=("v[0]", "v[1]"), outputs=("z[0]", "z[1]"), output=lambda t, x, u, p: 2.0 * u)
    return io_block(k, name="s", dt=None)


@pytest.mark.parametrize("connections, gather, v", [
    ([["s.v[0]", "a.y[1]"], ["s.v[1]", "a.y[2]"]], slice, [0.5, -0.25]),
    ([["s.v[0]", "a.y[2]"], ["s.v[1]", "a.y[1]"]], np.ndarray, [-0.25, 0.5]),
    ([["s.v[0]", ("a", "y[1]", 2.5)], ["s.v[1]", "a.y[2]"]], tuple, [1.25, -0.25]),
], ids=["slice", "index", "gain"])
def test_an_inf_output_reaches_only_what_is_wired_to_it(connections, gather, v):
    # a.y[0] = inf is read by no input (only by its own loop output): the inputs and the other loop
    # outputs, read by index, stay exact (a product with the 0/1 map would make them 0 * inf = NaN).
    sys = control.interconnect([_hold3(), _double()], connections=connections, inplist=[],
                               outlist=["s.z", "a.y[1]", "a.y[0]"], outputs=["sz[0]", "sz[1]", "ay1", "ay0"])
    p = plan(sys)
    assert isinstance(next(r for r in p.blocks if r.name == "s").gather, gather)
    out = run_kernels(p, np.array([[np.inf], [0.5], [-0.25]]), T)
    np.testing.assert_array_equal(out["sz"][:, 0], np.repeat(2.0 * np.array(v)[:, None], len(T), axis=1))
    np.testing.assert_array_equal(out["ay1"][0, 0], np.full(len(T), 0.5))
    np.testing.assert_array_equal(out["ay0"][0, 0], np.full(len(T), np.inf))


def test_the_update_gets_the_sample_time():
    # s_{k+1} = s_k + t_k from s_0 = 0: s_k = DT k (k - 1) / 2, as input_output_response gives.
    k = Kernel(inputs=(), outputs=("y[0]",), states=("s",), output=lambda t, x, u, p: x,
               update=lambda t, x, u, p: x + t, direct=())
    sys = control.interconnect([io_block(k, name="clock", dt=DT)], inplist=[], outlist=["clock.y"],
                               outputs=["cy"])
    n = np.arange(len(T))
    ref = _check_equal(sys, [0.0])
    np.testing.assert_allclose(ref[0], DT * n * (n - 1) / 2, rtol=1e-12, atol=1e-15)
