"""The filters' modules (issue 23): one home per idea, and one kernel skeleton for the Kalman filter and
the observer.

The placement table lives with the loop (:mod:`mrcontrol.placements`), the ``[filter]`` section in
:mod:`mrcontrol.blocks.filter_section`, the low-pass filter in :mod:`mrcontrol.blocks.lowpass`, the Kalman
filter in :mod:`mrcontrol.blocks.kalman`; :mod:`mrcontrol.blocks.filters` re-exports them. The Kalman
kernel and the observer's kernel are both :func:`~mrcontrol.blocks.kalman.estimator_kernel`: an observer
that is told of no command is the Kalman filter, to the last bit.
"""

import numpy as np
import pytest

from mrcontrol import placements
from mrcontrol.blocks import (
    controller,
    filter_section,
    filters,
    kalman,
    lowpass,
    observer,
)
from mrcontrol.blocks.filter_section import Filter
from mrcontrol.blocks.kalman import (
    KALMAN_COVARIANCE,
    KALMAN_STATES,
    estimator_kernel,
    kalman_initial_state,
    kalman_kernel,
    kalman_noise,
    kalman_settings,
    kalman_step,
)
from mrcontrol.blocks.observer import observer_initial_state, observer_kernel
from mrcontrol.blocks.sensor import Sensor
from mrcontrol.errors import ParameterError

L = 0.002
P0 = np.diag([1e-8, 1e-4, 1e2])


def _run(kernel, x0, inputs):
    """Outputs and final state of ``kernel`` over ``inputs`` (n_steps, n_inputs, B), from ``x0`` (n_states, B)."""
    p, x, out = kernel.prepared(), x0, []
    for u in inputs:
        out.append(kernel.output(0.0, x, u, p))
        x = kernel.update(0.0, x, u, p)
    return np.array(out), x


def _measurements(n_axes, n_members, n_steps=150, seed=3):
    # a parabola per axis and member, with ±0.1 mm uniform noise
    rng = np.random.default_rng(seed)
    t = L * np.arange(n_steps)[:, None, None]
    a = np.linspace(-9.0, 9.0, n_axes * n_members).reshape(1, n_axes, n_members)
    return 0.5 * a * t * t + rng.uniform(-1e-4, 1e-4, (n_steps, n_axes, n_members))


@pytest.mark.parametrize("n_axes, n_members, R, q", [
    (1, 1, 1e-8, 3e5),
    (2, 3, 3.3e-9, 1e3),
    (3, 2, 1e-12, 1e7),
])
def test_an_observer_told_of_no_command_is_the_kalman_filter_to_the_last_bit(n_axes, n_members, R, q):
    y = _measurements(n_axes, n_members)
    p0 = np.linspace(1e-3, 2e-3, n_axes)
    kf = kalman_kernel(n_axes, L, R, q)
    obs = observer_kernel(n_axes, L, Filter(measurement_variance=R, process_noise=q, input_gain=250.0))
    x0_kf = np.repeat(kalman_initial_state(p0, P0)[:, None], n_members, axis=1)
    x0_obs = np.repeat(observer_initial_state(p0, P0)[:, None], n_members, axis=1)
    out_kf, x_kf = _run(kf, x0_kf, y)
    out_obs, x_obs = _run(obs, x0_obs, np.concatenate([y, np.zeros_like(y)], axis=1))
    n = n_axes
    np.testing.assert_array_equal(out_obs[:, :3 * n], out_kf)                  # p̂, v̂ and â = d̂
    np.testing.assert_array_equal(out_obs[:, 3 * n:], out_kf[:, 2 * n:])       # d̂
    np.testing.assert_array_equal(x_obs[:3 * n], x_kf[:3 * n])                 # x̂
    np.testing.assert_array_equal(x_obs[4 * n:], x_kf[3 * n:])                 # P
    # told of a command b̄ u* = 2.5 m/s², the observer puts it in its model, not in d̂: d̂ ends 2.5 lower
    out_u, _ = _run(obs, x0_obs, np.concatenate([y, np.full_like(y, 0.01)], axis=1))
    np.testing.assert_allclose(out_u[-1, 3 * n:] - out_kf[-1, 2 * n:], -2.5, rtol=0, atol=0.05)


def test_the_kernels_equal_the_vectorised_step_by_hand():
    # Kalman: kalman_step on (3, n, B) with Q of kalman_noise; the state is x̂ then P, the output x̂
    y = _measurements(2, 2, n_steps=40)
    out, x_end = _run(kalman_kernel(2, L, 1e-8, 3e5), np.repeat(kalman_initial_state([0.0, 0.0], P0)[:, None], 2, 1), y)
    F = np.array([[1.0, L, 0.5 * L * L], [0.0, 1.0, L], [0.0, 0.0, 1.0]])
    x = np.zeros((3, 2, 2))
    P = np.broadcast_to(P0[:, :, None, None], (3, 3, 2, 2))
    for k, yk in enumerate(y):
        x, P = kalman_step(x, P, yk, F, kalman_noise(L, 3e5)[:, :, None, None], 1e-8)
        np.testing.assert_array_equal(out[k], x.reshape(6, 2))
    np.testing.assert_array_equal(x_end, np.concatenate([x.reshape(6, 2), P.reshape(18, 2)]))


def test_the_skeleton_keeps_the_inputs_after_y_for_the_next_step():
    # A step that changes nothing and outputs its memory: the output at k is the command of k-1.
    k = estimator_kernel(2, L, lambda x, P, y, m, F, Q, p: (x, P), lambda x, m, p: m,
                         inputs=("y", "u_sat"), outputs=("u_prev",), states=("p", "v", "d"), memory=("u_prev",),
                         covariance=KALMAN_COVARIANCE, params={}, prepare=lambda values: (np.zeros((3, 3, 1)),))
    assert k.inputs == ("y[0]", "y[1]", "u_sat[0]", "u_sat[1]")
    assert k.states[:8] == ("p[0]", "p[1]", "v[0]", "v[1]", "d[0]", "d[1]", "u_prev[0]", "u_prev[1]")
    assert k.states[8:10] == ("P00[0]", "P00[1]") and len(k.states) == 26
    inputs = np.array([[[0.0], [0.0], [u], [-u]] for u in (0.5, 1.5, 2.5)])
    out, x_end = _run(k, np.zeros((26, 1)), inputs)
    assert out[:, :, 0].tolist() == [[0.0, 0.0], [0.5, -0.5], [1.5, -1.5]]
    assert x_end[6:8, 0].tolist() == [2.5, -2.5]


def test_the_kalman_kernels_labels_and_settings():
    k = kalman_kernel(2, L, None, 3e5, sensor=Sensor("gaussian", 5e-5))
    assert k.outputs == ("p_hat[0]", "p_hat[1]", "v_hat[0]", "v_hat[1]", "a_hat[0]", "a_hat[1]")
    assert k.states[:6] == k.outputs and k.states[6:8] == ("P00[0]", "P00[1]") and len(k.states) == 24
    assert k.direct is None
    Q, R = k.prepared()
    np.testing.assert_array_equal(Q, kalman_noise(L, 3e5)[:, :, None])
    assert R == pytest.approx(2.5e-9, rel=1e-12)                      # σ² of the Gaussian sensor
    obs = observer_kernel(2, L, Filter(measurement_variance=1e-8), Gbar=0.0008)
    assert obs.direct == ("y",) and obs.states[6:8] == ("u_prev[0]", "u_prev[1]") and len(obs.states) == 26
    assert obs.prepared()[2] == pytest.approx(1250.0, rel=1e-12)      # b̄ = 1/Ḡ


@pytest.mark.parametrize("values, pattern", [
    ({"filter.measurement_variance": 1e-8, "filter.process_noise": -1.0},
     r"^filter\.process_noise = -1\.0: must be > 0$"),
    ({"filter.measurement_variance": 0.0, "filter.process_noise": 3e5},
     r"^filter\.measurement_variance = 0\.0: must be > 0$"),
])
def test_kalman_settings_refuse_a_bad_value_naming_it(values, pattern):
    with pytest.raises(ParameterError, match=pattern):
        kalman_settings(values, L)


def test_kalman_settings_take_r_from_the_sensor_unless_it_is_set():
    values = {"filter.measurement_variance": None, "filter.process_noise": 1e4, "sensor.noise": "uniform",
              "sensor.amplitude": 3e-4}
    filt, Q, R = kalman_settings(values, L, Sensor())
    assert filt == Filter(process_noise=1e4) and R == pytest.approx(3e-8, rel=1e-12)
    assert Q.shape == (3, 3, 1) and Q[2, 2, 0] == pytest.approx(1e4 * L, rel=1e-12)
    assert kalman_settings({**values, "filter.measurement_variance": 2e-8}, L, Sensor())[2] == 2e-8


def test_each_name_has_one_home_and_the_old_module_re_exports_it():
    homes = {"PLACEMENT_ESTIMATES": placements, "PLACEMENTS": placements, "Filter": filter_section,
             "PRIORS": filter_section, "filtered_derivative": lowpass, "lowpass_block": lowpass,
             "kalman_block": kalman, "measurement_variance": kalman, "KALMAN_NAME": kalman}
    for name, home in homes.items():
        assert getattr(filters, name) is getattr(home, name), name
    assert set(filters.__all__) <= set(placements.__all__) | set(filter_section.__all__) | set(lowpass.__all__) \
        | set(kalman.__all__)
    assert controller.PLACEMENT_ESTIMATES is placements.PLACEMENT_ESTIMATES
    assert observer.PRIORS is filter_section.PRIORS
    assert KALMAN_STATES == ("p_hat", "v_hat", "a_hat")


def test_a_placement_off_the_table_is_refused_listing_the_table():
    with pytest.raises(ParameterError, match=r"^filter\.placement = 'nowhere': must be one of 'none' \| 'feedback' "
                                             r"\| 'command' \| 'velocity' \| 'acceleration' \| 'kalman' "
                                             r"\| 'observer'$"):
        Filter(placement="nowhere")
