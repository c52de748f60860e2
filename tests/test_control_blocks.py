"""python-control's LTI blocks (discrete StateSpace, static gains, summing junctions) run in the batched
engine: each member equals control.input_output_response of the same loop, to 1e-12 relative."""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.control_blocks import lti_kernel
from mrcontrol.errors import ParameterError

DT = 0.01
T = np.arange(201) * DT


def _pi_loop(plant):
    """A held set-point (a state that keeps its value; it reads y with gain 0, python-control wants an
    input), a summing junction, a discrete PI, ``plant``."""
    ref = control.ss([[1.0]], [[0.0]], [[1.0]], [[0.0]], dt=DT, name="ref", inputs="y", outputs="r", states="r0")
    err = control.summing_junction(inputs=["r", "-y"], output="e", name="err")
    pi = control.ss([[1.0]], [[DT]], [[2.0]], [[0.5]], dt=DT, name="pi", inputs="e", outputs="u", states="z")
    return control.interconnect([ref, err, pi, plant], inplist=[], outlist=["y", "u"], outputs=["y", "u"])


def _plant():
    return mr.sampled(control.ss([[-2.0]], [[3.0]], [[1.0]], [[0.0]], name="plant", inputs="u", outputs="y",
                                 states="x"), DT)


def test_a_loop_of_python_control_lti_blocks_runs_batched_and_equals_input_output_response():
    loop = _pi_loop(_plant())
    X0 = np.array([[1.0, 0.5, -2.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.3]])     # rows r0, z, x; a member per column
    res = mr.batch_response(loop, T, X0)
    for m in range(X0.shape[1]):
        ref = control.input_output_response(loop, T, 0, X0[:, m])
        np.testing.assert_allclose(res.signals["y"][0, m], ref.outputs[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(res.signals["u"][0, m], ref.outputs[1], rtol=1e-12, atol=1e-15)
    assert abs(res.signals["y"][0, 0, -1] - 1.0) < 0.05 < abs(res.signals["y"][0, 0, 20] - 1.0)   # it follows r


def test_an_lti_block_inserted_in_the_thesis_loop_runs_in_both_engines():
    sc = mr.Scenario().updated({"simulation.duration": 0.2})
    loop = mr.build_loop(sc)
    a = np.exp(-sc.simulation.sample_time / 0.004)                         # a 4 ms first-order coil lag
    lag = control.ss([[a]], [[1 - a]], [[1.0]], [[0.0]], dt=sc.simulation.sample_time, name="coil",
                     inputs="u_c", outputs="u_l", states="ul")
    lagged = mr.insert_block(loop, lag, "sat.u_sat", "plant.u")
    x0 = mr.initial_state(sc, lagged, extra={"coil": [0.0]})
    res = mr.batch_response(lagged, sc.simulation.times, x0, record=["p"])
    ref = control.input_output_response(lagged, sc.simulation.times, 0, x0)
    np.testing.assert_allclose(res.signals["p"][0, 0], mr.signal(ref, "p")[0], rtol=1e-12, atol=1e-15)
    plain = mr.batch_response(loop, sc.simulation.times, mr.initial_state(sc, loop), record=["p"])
    assert not np.allclose(res.signals["p"], plain.signals["p"], rtol=0, atol=1e-9)   # the lag changes the run


def test_the_kernel_of_a_static_gain_and_its_feedthrough():
    k = lti_kernel(control.ss([], [], [], [[2.0, 0.0]], inputs=["a", "b"], outputs="c"))
    assert k.direct == ("a",) and k.update is None
    np.testing.assert_array_equal(k.output(0.0, np.zeros((0, 2)), np.array([[1.0, 2.0], [5.0, 6.0]]), None),
                                  [[2.0, 4.0]])


def test_a_continuous_lti_block_is_refused_naming_sampled():
    plant = control.ss([[-2.0]], [[3.0]], [[1.0]], [[0.0]], name="plant", inputs="u", outputs="y", states="x")
    with pytest.raises(ParameterError, match=r"^block 'plant' is continuous-time \(dt = 0\): .* "
                                             r"mrcontrol\.sampled\(plant, dt\)$"):
        lti_kernel(plant)


def _user_loop():
    """A plain python-control loop: a step reference (nlsys), a summing junction, a discrete PI (ss) and
    a continuous nonlinear plant sampled by mr.sampled, with a parameter ``a``: no mrcontrol kernel."""
    ref = control.nlsys(None, lambda t, x, u, p: np.array([1.0 if t >= 0.1 else 0.0]), inputs=0, outputs="r",
                        name="ref", dt=DT)
    err = control.summing_junction(inputs=["r", "-y"], output="e", name="err")
    pi = control.ss([[1.0]], [[DT]], [[2.0]], [[0.5]], dt=DT, name="pi", inputs="e", outputs="u", states="z")
    plant = mr.sampled(control.nlsys(lambda t, x, u, p: p["a"] * x + 3.0 * u - 0.1 * x ** 3,
                                     lambda t, x, u, p: x, inputs="u", outputs="y", states="x", name="plant",
                                     params={"a": -2.0}), DT)
    return control.interconnect([ref, err, pi, plant], inplist=[], outlist=["y", "u"], outputs=["y", "u"])


def test_a_users_nlsys_blocks_run_with_each_members_params():
    loop, gains = _user_loop(), [-2.0, -1.0, -4.0]
    res = mr.batch_response(loop, T, np.zeros(2), params={"a": gains})
    for m, a in enumerate(gains):                # the same functions on the same values: the same bits
        ref = control.input_output_response(loop, T, 0, np.zeros(2), params={"a": a})
        np.testing.assert_array_equal(res.signals["y"][0, m], ref.outputs[0])
        np.testing.assert_array_equal(res.signals["u"][0, m], ref.outputs[1])
    assert res.member_by_member == {}            # both broadcast over members: probed, and run at once
    assert "member by member" not in repr(res)
    assert not np.array_equal(res.signals["y"][0, 0], res.signals["y"][0, 1])


def test_a_probe_finds_which_inputs_an_nlsys_output_reads():
    from mrcontrol.control_blocks import nlsys_kernel
    plant = mr.sampled(control.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs="u", outputs="y",
                                     states="x", name="plant"), DT)
    both = control.nlsys(None, lambda t, x, u, p: u[0] * u[1], inputs=["a", "b"], outputs="c", name="prod")
    assert nlsys_kernel(plant).direct == () and nlsys_kernel(both).direct == ("a", "b")


def test_an_nlsys_returning_the_wrong_shape_is_refused_naming_the_block():
    loop = _user_loop()
    bad = control.nlsys(None, lambda t, x, u, p: np.array([1.0, 2.0]), inputs=0, outputs="r", name="ref", dt=DT)
    with pytest.raises(ParameterError, match=r"^block 'ref': its output function returned array\(\[1\., 2\.\]\); "
                                             r"expected 1 real number\(s\), one per output$"):
        mr.batch_response(mr.replace_block(loop, bad), T, np.zeros(2))


def test_a_continuous_nlsys_is_refused_naming_sampled():
    from mrcontrol.control_blocks import nlsys_kernel
    plant = control.nlsys(lambda t, x, u, p: -x + u, lambda t, x, u, p: x, inputs="u", outputs="y", states="x",
                          name="plant")
    with pytest.raises(ParameterError, match=r"mrcontrol\.sampled\(plant, dt\)$"):
        nlsys_kernel(plant)
