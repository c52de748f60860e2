"""A plain python-control diagram, the user's own blocks and a continuous plant sampled by
mrcontrol.sampled, works with the rest of mrcontrol: insert_block, replace_block, connections, diagram,
linearize, per-member params and inputs; each batched member equals control.input_output_response."""

import control
import numpy as np
import pytest

import mrcontrol as mr

DT = 0.01
T = np.arange(201) * DT
STEP = np.where(T >= 0.1, 1.0, 0.0)


def _loop():
    """A continuous first-order plant (gain parameter ``k`` in an nlsys) sampled by RK4, a discrete PI
    (a c2d'd transfer function), a summing junction, and the reference r an external input."""
    plant = mr.sampled(control.nlsys(lambda t, x, u, p: (-x + p["k"] * u) / 0.5, lambda t, x, u, p: x,
                                     inputs="u", outputs="y", states="x", name="plant", params={"k": 1.0}), DT)
    pi = control.ss(control.c2d(control.tf([2.0, 4.0], [1.0, 0.0]), DT), name="pi", inputs="e", outputs="u")
    err = control.summing_junction(inputs=["r", "-y"], output="e", name="err")
    return control.interconnect([plant, pi, err], inplist=["err.r"], inputs=["r"], outlist=["plant.y", "pi.u"],
                                outputs=["y", "u"])


def _agree(loop, params=None, U=STEP):
    """Each member of batch_response against input_output_response: the same bits."""
    ks = params["k"] if params else [None]
    res = mr.batch_response(loop, T, np.zeros(loop.nstates), params=params, inputs=U)
    for m, k in enumerate(ks):
        u = U if np.ndim(U) < 3 else U[:, m]
        ref = control.input_output_response(loop, T, u, 0, params=None if k is None else {"k": k})
        np.testing.assert_array_equal(res.signals["y"][0, m], ref.outputs[0])
        np.testing.assert_array_equal(res.signals["u"][0, m], ref.outputs[1])
    return res


def test_the_loop_with_params_and_inputs_per_member():
    U = np.stack([STEP, 2 * STEP, 0.5 * STEP])[None]                # (1, 3, n_t)
    res = _agree(_loop(), {"k": [1.0, 0.5, 2.0]}, U)
    assert res.member_by_member == {}                                  # the plant's functions broadcast
    final = res.signals["y"][0, :, -1]
    np.testing.assert_allclose(final, [1.0, 2.0, 0.5], rtol=0.03)      # the integral: y -> r (k = 0.5 slowest)


def test_a_sampled_lag_inserted_on_a_wire():
    lag = mr.sampled(control.ss([[-20.0]], [[20.0]], [[1.0]], [[0.0]], name="lag", inputs="u", outputs="y"), DT)
    loop = mr.insert_block(_loop(), lag, "pi.u", "plant.u")
    assert [s.name for s in loop.syslist] == ["plant", "pi", "lag", "err"]
    _agree(loop, {"k": [1.0, 2.0]})


def test_a_replaced_controller():
    faster = control.ss(control.c2d(control.tf([4.0, 8.0], [1.0, 0.0]), DT), name="pi", inputs="e", outputs="u")
    loop = mr.replace_block(_loop(), faster)
    res = _agree(loop, {"k": [1.0]})
    slow = mr.batch_response(_loop(), T, np.zeros(2), inputs=STEP)
    assert np.abs(res.signals["y"][0, 0, 30] - 1) < np.abs(slow.signals["y"][0, 0, 30] - 1)


def test_connections_and_diagram_list_the_users_wires():
    loop = _loop()
    wires = {(c.source, c.source_signal, c.destination, c.destination_signal, c.kind) for c in mr.connections(loop)}
    assert wires >= {(None, "r", "err", "r", "input"), ("pi", "u", "plant", "u", "connection"),
                     ("err", "e", "pi", "e", "connection"), ("plant", "y", "err", "y", "connection")}
    d = mr.diagram(loop)
    assert '"err" -> "pi"' in d.dot and '"pi" -> "plant"' in d.dot


@pytest.mark.parametrize("k", [1.0, 2.0])
def test_linearize_gives_the_closed_loop_of_the_sampled_plant_and_the_pi(k):
    # independent: the exact ZOH of the linear plant (RK4 to 1e-9 at ten sub-steps) in feedback with the PI
    loop = _loop()
    lin = mr.linearize(loop, np.zeros(loop.nstates), 0, params={"k": k})
    plant = control.c2d(control.tf([k], [0.5, 1.0]), DT)
    pi = control.c2d(control.tf([2.0, 4.0], [1.0, 0.0]), DT)
    want = np.sort_complex(control.poles(control.feedback(pi * plant, 1)))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(lin.A)), want, rtol=1e-8)
