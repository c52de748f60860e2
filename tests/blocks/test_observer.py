"""The input-aware disturbance observer (``filter.placement = "observer"``): its model by hand, its
estimate of a constant disturbance, its linearisation, both engines, the linear analysis and its errors."""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.blocks.filters import Filter, kalman_design
from mrcontrol.blocks.observer import (
    OBSERVER_OUTPUTS,
    observer_block,
    observer_initial_state,
    observer_input_gain,
    observer_kernel,
    observer_step,
)
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError
from mrcontrol.studies import linear_analysis as la

L = 0.002
B_TRUE = 1.95e6 / 8000.0          # V M / m = M / ρ_r, (m/s²)/(T/m)


def _plant_run(d, b, u, p0=0.0, v0=0.0):
    """Exact samples of p̈ = b u + d with u held over each period (what the observer assumes)."""
    p, v, out = p0, v0, []
    for uk in u:
        out.append(p)
        a = b * uk + d
        p, v = p + L * v + 0.5 * L * L * a, v + L * a
    return np.array(out)


@pytest.mark.parametrize("d, b", [(-8.51, B_TRUE), (3.0, 1000.0), (0.0, 50.0)])
def test_noise_free_it_estimates_a_constant_disturbance_exactly(d, b):
    rng = np.random.default_rng(5)
    u = 0.03 + 0.01 * rng.standard_normal(600)                       # any known command sequence
    y = _plant_run(d, b, u)
    blk = observer_block(1, L, Filter(measurement_variance=1e-14, process_noise=1e-6, input_gain=b))
    x = observer_initial_state([0.0], np.diag([1e-14, 1e-4, 1e2]))
    for k in range(len(u)):
        x = blk.dynamics(k * L, x, [y[k], u[k]])
    assert x[2] == pytest.approx(d, abs=1e-9)                          # d̂ from 0 to d, within 1e-9 m/s²
    assert abs(x[0] - y[-1]) < 1e-12                                  # and p̂ is the (exact) measurement


def test_one_step_by_hand():
    # Predict x⁻ = F x + [L²/2, L, 0] b̄ u*_{k-1}, then the Kalman update with y_k (filterpy's equations).
    kf = kalman_design(L, 1e-8, 10.0)
    x0 = np.array([1e-3, 2e-3, -8.0])
    P0 = np.diag([1e-8, 1e-4, 1e2])
    b, u1, y = 250.0, 0.03, 1.2e-3
    x, P = observer_step(x0, P0, y, u1, kf.F, kf.Q, 1e-8, b, L)
    xm = kf.F @ x0 + np.array([0.5 * L * L, L, 0.0]) * b * u1
    Pm = kf.F @ P0 @ kf.F.T + kf.Q
    K = Pm[:, 0] / (Pm[0, 0] + 1e-8)
    np.testing.assert_allclose(x, xm + K * (y - xm[0]), rtol=1e-12)
    ikh = np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(P, ikh @ Pm @ ikh.T + np.outer(K, K) * 1e-8, rtol=1e-10, atol=1e-24)


def test_outputs_the_acceleration_of_the_last_period():
    blk = observer_block(1, L, Filter(measurement_variance=1e-8, input_gain=250.0))
    x = observer_initial_state([0.0], np.diag([1e-8, 1e-4, 1e2]), d0=-8.0)
    x[3] = 0.04                                                       # u*_{k-1}
    p_hat, v_hat, a_hat, d_hat = blk.output(0.0, x, [0.0, 0.5])       # u_sat now does not feed through
    assert a_hat == pytest.approx(250.0 * 0.04 + d_hat, rel=1e-14)
    assert blk.output(0.0, x, [0.0, 0.0]).tolist() == blk.output(0.0, x, [0.0, 0.5]).tolist()
    assert blk.dynamics(0.0, x, [0.0, 0.5])[3] == 0.5                 # stored for the next sample


@pytest.mark.parametrize("input_gain, Gbar, want", [(None, 0.001, 1000.0), (243.75, 0.001, 243.75),
                                                    (None, (0.001, 0.002), [[1000.0], [500.0]])])
def test_input_gain_default_is_one_over_gbar(input_gain, Gbar, want):
    np.testing.assert_allclose(observer_input_gain(input_gain, Gbar), want, rtol=1e-15)


def test_its_linearisation_matches_its_simulation_for_a_small_step():
    blk = observer_block(2, L, Filter(measurement_variance=3.3e-9, process_noise=1.0, input_gain=B_TRUE))
    x0 = observer_initial_state([1e-3, -2e-3], np.diag([3.3e-9, 1e-4, 1e-2]), d0=[0.0, -8.5])
    u0 = np.array([1.1e-3, -1.9e-3, 0.03, 0.035])
    lin = control.linearize(blk, x0, u0)
    for dx, du in [(1e-9 * np.eye(x0.size)[0], 0.0 * u0), (0.0 * x0, np.array([1e-8, 0.0, 0.0, 0.0])),
                   (0.0 * x0, np.array([0.0, 0.0, 0.0, 1e-6]))]:
        step = blk.dynamics(0.0, x0 + dx, u0 + du) - blk.dynamics(0.0, x0, u0)
        np.testing.assert_allclose(step, lin.A @ dx + lin.B @ du, rtol=1e-5, atol=1e-15)
        out = blk.output(0.0, x0 + dx, u0 + du) - blk.output(0.0, x0, u0)
        np.testing.assert_allclose(out, lin.C @ dx + lin.D @ du, rtol=1e-5, atol=1e-15)


def _observer_scenario(**changes):
    return mr.presets.NOISE_SCENARIO.updated({
        "filter.placement": "observer", "controller.acceleration_estimate": "central", "simulation.duration": 1.0,
        **changes})


@pytest.mark.parametrize("changes", [{}, {"filter.prior": "model", "filter.input_gain": B_TRUE},
                                     {"simulation.axes": None, "trajectory.preset": "thesis-2d"}])
def test_both_engines_agree(changes):
    sc = _observer_scenario(**changes)
    members = [sc.updated({"simulation.seed": s}) for s in (0, 1)]
    batch = mr.simulate_batch(members, record=("p", "u_sat", "d_hat"))
    ref = mr.simulate(members[1]).response
    for s in ("p", "u_sat", "d_hat"):
        assert np.max(np.abs(batch.signals[s][:, 1] - mr.signal(ref, s))) <= 1e-9, s


def test_the_loop_wires_the_observer_between_the_sensor_the_actuator_and_the_law():
    loop = mr.build_loop(_observer_scenario())
    wires = {(c.source, c.source_signal, c.destination, c.destination_signal) for c in mr.connections(loop)}
    for w in [("sensor", "y[0]", "obs", "y[0]"), ("sat", "u_sat[0]", "obs", "u_sat[0]"),
              ("obs", "p_hat[0]", "ctrl", "y[0]"), ("obs", "v_hat[0]", "ctrl", "v_hat[0]"),
              ("obs", "a_hat[0]", "ctrl", "a_hat[0]")]:
        assert w in wires
    assert loop.output_labels[-4:] == [f"{s}[0]" for s in OBSERVER_OUTPUTS]
    assert {"filter.input_gain", "filter.process_noise", "controller.Gbar"} <= set(loop.params)


def test_the_prior_starts_at_the_acceleration_at_rest():
    sc = _observer_scenario(**{"filter.prior": "model"})
    loop = mr.build_loop(sc)
    x0 = dict(zip(loop.state_labels, mr.initial_state(sc, loop)))
    k = mr.plant_constants(sc.bead, sc.blood, sc.up)
    drag = mr.drag_force(np.array([sc.flow.mean]), k.radius, k.fluid_density, k.viscosity)[0]   # flow down
    assert x0["obs_d_obs[0]"] == pytest.approx((-k.weight[0] - drag) / k.mass, rel=1e-12)
    assert dict(zip(loop.state_labels, mr.initial_state(_observer_scenario(), loop)))["obs_d_obs[0]"] == 0.0


def test_the_linear_analysis_sees_the_observer():
    h = la.hover_scenario(_observer_scenario(**{"filter.input_gain": B_TRUE, "controller.Gbar": 1 / B_TRUE}))
    assert la.linearize_loop(h).spectral_radius < 1.0
    loop, xeq = la.operating_point(h)
    found = dict(zip(loop.state_labels, xeq))
    # at hover the observer's d̂ balances the trim command: b̄ u* + d̂ = 0
    assert found["obs_d_obs[0]"] == pytest.approx(-B_TRUE * la.trim_command(h)[0], rel=1e-7)
    assert la.noise_path(h)["var_u"] > 0.0


@pytest.mark.parametrize("key, value, pattern", [
    ("filter.process_noise", 0.0, r"filter\.process_noise = 0\.0: must be > 0"),
    ("filter.input_gain", -250.0, r"filter\.input_gain = -250\.0: must be > 0"),
    ("filter.prior", "guess", r"filter\.prior = 'guess'"),
])
def test_a_bad_setting_gets_one_clear_line(tmp_path, capsys, key, value, pattern):
    with pytest.raises(ParameterError, match=pattern):
        _observer_scenario(**{key: value})
    section, field = key.split(".")
    f = tmp_path / "bad.toml"
    f.write_text(f'[filter]\nplacement = "observer"\n{field} = {value!r}\n'.replace("'", '"'))
    assert main(["simulate", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert key in err[0]


def test_the_kernel_refuses_to_guess_its_gain_or_its_variance():
    with pytest.raises(ParameterError, match=r"filter\.input_gain = None: the observer needs the controller's Gbar"):
        observer_kernel(1, L, Filter(measurement_variance=1e-8))
    with pytest.raises(ParameterError, match=r"filter\.measurement_variance = None: the observer needs the sensor"):
        observer_kernel(1, L, Filter(input_gain=250.0))


@pytest.mark.slow
def test_analyze_reports_the_observer_loop_and_says_where_its_gbar_limit_comes_from():
    import mrcontrol.studies.analysis_report as an
    sc = mr.load_scenario(str(__import__("pathlib").Path(__file__).resolve().parents[2]
                              / "examples" / "scenarios" / "observer.toml"))
    r = an.analyze(sc, progress=False, seeds=2, flow_speeds=[0.045], placements=["observer"])
    assert r["closed_loop_spectral_radius"] < 1.0
    assert r["gain_margin"] > 1.0 and 0.0 < r["phase_margin"] < 180.0
    assert r["gbar_limit_note"].startswith("The Ḡ limit below is that of the same loop without the "
                                           "disturbance observer")
    assert r["noise_ranking_predicted"] == ["observer"]
