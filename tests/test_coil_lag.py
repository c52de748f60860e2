"""examples/coil_lag.py: a coil lag of one's own, in python-control and in the batched runner alike."""

import importlib.util
from pathlib import Path

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol import ParameterError, UnknownKeyError

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "coil_lag.py"


def _module():
    """Import ``examples/coil_lag.py`` (its ``main`` does not run), as tests/test_examples.py does."""
    spec = importlib.util.spec_from_file_location("example_coil_lag", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


coil = _module()

# 1.5 s is the first trajectory segment, the Fig. 3-5b transient the peak is taken over; python-control
# steps the loop one Python call per block and sample (~0.5 s per second of run), so the full 5 s for
# 100 members would take minutes. The batch runs all 100 members; python-control checks 3 of them.
SC = mr.Scenario().updated({"simulation.duration": 1.5})
L, N = SC.simulation.sample_time, SC.n_axes
T = SC.simulation.times


@pytest.fixture(scope="module")
def lagged():
    return coil.lagged_loop(SC)


@pytest.fixture(scope="module")
def batch(lagged):
    loop, x0 = lagged
    return mr.batch_response(loop, T, x0, params={"coil.tau": list(coil.TAUS)})


def test_sweep_has_100_members_from_1_to_10_ms_with_5_ms():
    assert len(coil.TAUS) == 100 and coil.TAUS[0] == 0.001 and coil.TAUS[-1] == 0.010
    assert coil.TAU in coil.TAUS and np.all(np.diff(coil.TAUS) > 0)


@pytest.mark.parametrize("i", [0, int(np.flatnonzero(coil.TAUS == coil.TAU)[0]), 99])
def test_python_control_equals_batch(lagged, batch, i):
    loop, x0 = lagged
    tau = float(coil.TAUS[i])
    resp = control.input_output_response(loop, T, 0, x0, params={"coil.tau": tau})
    assert batch.params[i]["coil.tau"] == tau
    np.testing.assert_allclose(batch.signals["p"][:, i], mr.signal(resp, "p"), rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.signals["u_sat"][:, i], mr.signal(resp, "u_sat"), rtol=0, atol=1e-9)


@pytest.mark.parametrize("tau", [0.001, 0.005, 0.0123])
def test_step_response_by_hand(tau):
    # u_c[k] = u*(1 - exp(-k L / tau)) from u_c[0] = 0, for a constant command held each period.
    u_star, k = 0.0437, np.arange(60)
    expected = u_star * (1.0 - np.exp(-k * L / tau))
    block = coil.coil_lag_block(1, L, tau)
    resp = control.input_output_response(block, k * L, u_star, [0.0])
    np.testing.assert_allclose(resp.outputs, expected, rtol=1e-15, atol=0)
    # the kernel alone, several members along the trailing batch axis (each its own command)
    kern = coil.coil_lag_kernel(2, L, tau)
    p = kern.prepared()
    x, u = np.zeros((2, 3)), np.array([[u_star, -u_star, 0.0], [1.0, 2.0, 3.0]])
    for kk in k:
        np.testing.assert_allclose(kern.output(0.0, x, u, p), u * (1.0 - np.exp(-kk * L / tau)),
                                   rtol=1e-15, atol=0)
        x = kern.update(0.0, x, u, p)


def test_kernel_has_no_direct_feedthrough():
    kern = coil.coil_lag_kernel(3, L)
    assert kern.direct_inputs() == [] and kern.params == {"coil.tau": 0.005}
    assert kern.inputs == ("u[0]", "u[1]", "u[2]") and kern.outputs == kern.states == ("u_c[0]", "u_c[1]", "u_c[2]")
    assert kern.prepared() == np.exp(-L / 0.005)


def _delay_block(n):
    """A pure one-period delay ``y[k] = u[k-1]``, the limit of the lag as tau -> 0."""
    lab = tuple(mr.vector_labels("u_c", n))
    kern = mr.Kernel(inputs=tuple(mr.vector_labels("u", n)), outputs=lab, states=lab, direct=(),
                     output=lambda t, x, u, p: x, update=lambda t, x, u, p: u)
    return mr.io_block(kern, name="coil", dt=L)


def test_tiny_tau_is_one_period_of_delay(lagged):
    # a = exp(-L / 1e-9) = 0 exactly, so u_c[k+1] = u*[k]: the lag becomes a pure delay of one period,
    # which is not the same as no block at all.
    loop, x0 = lagged
    assert coil.coil_lag_kernel(N, L).prepared({"coil.tau": 1e-9}) == 0.0
    tiny = mr.batch_response(loop, T, x0, params={"coil.tau": 1e-9}).signals
    delayed = mr.insert_block(mr.build_loop(SC), _delay_block(N), "sat.u_sat", "plant.u")
    # x0 as one column: batch_response(loop, T, x0_1d) without params returns 0 members (package bug)
    x0_delayed = mr.initial_state(SC, delayed, extra={"coil": np.zeros(N)})[:, None]
    ref = mr.batch_response(delayed, T, x0_delayed).signals
    np.testing.assert_allclose(tiny["p"], ref["p"], rtol=0, atol=1e-12)
    plain = mr.simulate_batch([SC]).signals
    assert np.max(np.abs(tiny["p"] - plain["p"])) > 1e-4          # the delay changes p by > 0.1 mm


def test_tiny_tau_plant_reads_the_delayed_command(lagged):
    # The plant alone, fed u_sat delayed by one period (0 first: the coil's initial state), with the
    # loop's flow and disturbance, retraces the lagged loop's p.
    loop, x0 = lagged
    tiny = control.input_output_response(loop, T, 0, x0, params={"coil.tau": 1e-9})
    blocks = mr.build_blocks(SC)
    open_plant = control.interconnect(
        [blocks["flow"], blocks["dist"], blocks["plant"]], connections=[["plant.v_f", "flow.v_f"],
                                                                        ["plant.d", "dist.d"]],
        inplist=["plant.u"], inputs=mr.vector_labels("u", N), outlist=["plant.p"],
        outputs=mr.vector_labels("p", N), name="open", check_unused=False)
    u = mr.signal(tiny, "u_sat")
    u_delayed = np.concatenate([np.zeros((N, 1)), u[:, :-1]], axis=1)
    x_plant = np.concatenate([np.asarray(SC.trajectory.start, dtype=float), np.zeros(N)])
    p = control.input_output_response(open_plant, T, u_delayed, x_plant).outputs.reshape(N, -1)
    np.testing.assert_allclose(p, mr.signal(tiny, "p"), rtol=0, atol=1e-12)


@pytest.mark.parametrize("tau, match", [
    (0.0, r"coil\.tau = 0\.0: must be a finite real number > 0"),
    (-0.005, r"coil\.tau = -0\.005: must be a finite real number > 0"),
    (float("nan"), r"coil\.tau = nan"),
    ("5 ms", r"coil\.tau = '5 ms': must be a finite real number > 0"),
    (None, r"coil\.tau = None"),
    (True, r"coil\.tau = True"),
])
def test_prepare_refuses_bad_tau(tau, match):
    kern = coil.coil_lag_kernel(1, L)
    with pytest.raises(ParameterError, match=match):
        kern.prepared({"coil.tau": tau})
    with pytest.raises(ParameterError, match=match):
        coil.coil_lag_block(1, L, tau)


def test_bad_tau_refused_in_both_runners(lagged):
    loop, x0 = lagged
    with pytest.raises(ParameterError, match=r"coil\.tau = 0: must be .* > 0"):
        mr.batch_response(loop, T[:5], x0, params={"coil.tau": [0.005, 0]})
    with pytest.raises(ParameterError, match=r"coil\.tau = -1\.0"):
        control.input_output_response(loop, T[:5], 0, x0, params={"coil.tau": -1.0})


def test_unknown_param_suggests_coil_tau(lagged):
    loop, x0 = lagged
    assert "coil.tau" in loop.params
    with pytest.raises(UnknownKeyError, match=r"unknown parameter 'coil\.tua' \(did you mean 'coil\.tau'\?\)"):
        mr.batch_response(loop, T, x0, params={"coil.tua": [0.005, 0.006]})


def test_lag_raises_the_transient_peak(batch):
    s = batch.signals
    i5 = int(np.flatnonzero(coil.TAUS == coil.TAU)[0])
    peaks = coil.run_metrics(SC, T, s["p_d"], s["p"], s["u_sat"])["transient_peak_mm"]
    plain = mr.simulate_batch([SC])
    ref = float(plain.metrics["transient_peak_mm"][0])
    assert ref == pytest.approx(0.2875, abs=5e-5)                  # Fig. 3-5b, README
    assert peaks[i5] > ref + 2.0                                    # 2.943 mm against 0.2875 mm
    assert np.all(peaks > ref) and np.all(np.diff(peaks[::11]) > 0)   # a slower coil, a larger peak
