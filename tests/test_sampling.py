"""mr.sampled: a continuous block as a discrete one, its inputs held over each period."""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.errors import ParameterError
from mrcontrol.sampling import rk4_hold, sampled

DT = 0.01
T = np.arange(301) * DT
A, B, C = -2.0, 3.0, 1.0                      # dx/dt = -2 x + 3 u, y = x


def _lti():
    return control.ss([[A]], [[B]], [[C]], [[0.0]], name="plant", inputs="u", outputs="y", states="x")


def _nl(a=A):
    return control.nlsys(lambda t, x, u, p: p["a"] * x + B * u, lambda t, x, u, p: C * x, name="plant",
                         inputs="u", outputs="y", states="x", params={"a": a})


def _loop(plant):
    """A discrete PI controller (dt = DT) on ``plant``, the error from a summing junction, a unit step."""
    pi = control.ss([[1.0]], [[DT]], [[2.0]], [[0.5]], dt=DT, name="pi", inputs="e", outputs="u", states="z")
    err = control.summing_junction(inputs=["r", "-y"], output="e", name="err")
    return control.interconnect([plant, pi, err], inplist=["r"], outlist=["y", "u"], inputs="r",
                                outputs=["y", "u"])


def test_an_lti_block_is_control_c2d_zero_order_hold():
    d, ref = sampled(_lti(), DT), control.c2d(_lti(), DT, method="zoh")
    for m in "ABCD":
        np.testing.assert_array_equal(getattr(d, m), getattr(ref, m))
    assert (d.dt, d.name, d.input_labels, d.output_labels, d.state_labels) == (DT, "plant", ["u"], ["y"], ["x"])
    assert float(d.A[0, 0]) == pytest.approx(np.exp(A * DT), rel=1e-15)


def test_a_transfer_function_stays_one():
    tf = control.tf([3.0], [1.0, 2.0], name="g")
    d = sampled(tf, DT)
    assert isinstance(d, control.TransferFunction) and d.dt == DT and d.name == "g"
    np.testing.assert_allclose(d.num[0][0], control.c2d(tf, DT).num[0][0], rtol=0, atol=0)


def test_a_nonlinear_block_by_rk4_equals_the_exact_hold_of_its_linear_dynamics():
    d = sampled(_nl(), DT, substeps=10)
    assert isinstance(d, control.NonlinearIOSystem) and d.dt == DT and d.params == {"a": A}
    ad = control.c2d(_lti(), DT)
    x = np.array([0.3])
    for u in (1.0, -2.0, 0.5):                 # one period with u held, against x' = e^{A dt} x + ... u
        x_next = d.dynamics(0.0, x, np.array([u]))
        np.testing.assert_allclose(x_next, ad.A @ x + ad.B @ [u], rtol=1e-11, atol=0)
        x = x_next


def test_the_mixed_loop_runs_in_python_control_and_matches_the_exact_plant():
    with pytest.raises(ValueError, match="incompatible timebases"):
        _loop(_nl())                           # what python-control says to the loop as drawn
    fast = control.input_output_response(_loop(sampled(_nl(), DT)), T, np.ones_like(T))
    exact = control.input_output_response(_loop(sampled(_lti(), DT)), T, np.ones_like(T))
    np.testing.assert_allclose(fast.outputs, exact.outputs, rtol=0, atol=1e-11)
    assert abs(fast.outputs[0, -1] - 1.0) < 0.005 < abs(fast.outputs[0, 50] - 1.0)   # the PI loop settles on the step


def test_params_reach_the_sampled_block():
    loop = _loop(sampled(_nl(), DT))
    slow = control.input_output_response(loop, T, np.ones_like(T), params={"a": -0.5})
    ref = control.input_output_response(_loop(sampled(_nl(a=-0.5), DT)), T, np.ones_like(T))
    np.testing.assert_array_equal(slow.outputs, ref.outputs)
    base = control.input_output_response(loop, T, np.ones_like(T))
    assert not np.array_equal(slow.outputs, base.outputs)


def test_a_static_block_gets_no_timebase():
    gain = control.nlsys(None, lambda t, x, u, p: 2.0 * u, inputs="a", outputs="b", name="k")
    d = sampled(gain, DT)
    assert d.dt is None and d.nstates == 0 and float(d.output(0, [], [1.5])[0]) == 3.0


def test_rk4_hold_is_fourth_order():
    exact = np.exp(-1.0)
    errors = [abs(rk4_hold(lambda t, x, u: -x, 0.0, np.array([1.0]), np.array([0.0]), 1.0, n)[0] - exact)
              for n in (4, 8)]
    assert 14 < errors[0] / errors[1] < 18                 # halving the step cuts the error about 16x


@pytest.mark.parametrize(("args", "kwargs", "match"), [
    (("not a system", DT), {}, r"^sampled: sys = 'not a system': must be a python-control system"),
    ((control.c2d(_lti(), DT), DT), {},
     r"^sampled: block 'plant\$sampled' has dt = 0\.01: it is not continuous-time \(dt = 0\)"),
    ((_lti(), 0.0), {}, r"^sampled: dt = 0\.0: must be > 0"),
    ((_lti(), float("nan")), {}, r"^sampled: dt = nan"),
    ((_lti(), DT), {"method": "rk4"}, r"^sampled: method = 'rk4': block 'plant' is LTI"),
    ((_nl(), DT), {"method": "zoh"}, r"^sampled: method = 'zoh': block 'plant' is nonlinear"),
    ((_nl(), DT), {"substeps": 0}, r"^sampled: substeps = 0: must be >= 1 and <= 100"),
    ((_nl(), DT), {"substeps": 101}, r"^sampled: substeps = 101: must be >= 1 and <= 100"),
    ((_nl(), DT), {"name": ""}, r"^sampled: name = '': must be a non-empty str"),
])
def test_bad_input_is_refused_in_one_line(args, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        sampled(*args, **kwargs)


def test_mrcontrol_sampled_is_this_function():
    assert mr.sampled is sampled and "sampled" in mr.__all__
