"""The Fig. 3-1 closed loop: wiring, signals, determinism, and the thesis's Fig. 3-5b numbers."""

import importlib

import numpy as np
import pytest

import mrcontrol as mc
from mrcontrol.blocks.actuator import saturate
from mrcontrol.blocks.controller import ControllerState, Reference, control_gains, controller_law
from mrcontrol.blocks.environment import disturbance_force
from mrcontrol.blocks.plant import plant_constants, rk4_hold_step
from mrcontrol.blocks.sensor import noise_table
from mrcontrol.blocks.trajectory import evaluate_trajectory
from mrcontrol.scenario import Scenario, scenario_from_dict

SUBSYSTEMS = ["traj", "flow", "dist", "noise", "sensor", "ctrl", "sat", "plant", "err"]


def test_loop_structure():
    loop = mc.build_loop()
    assert loop.name == "loop"
    assert loop.output_labels == ["p[0]", "v[0]", "p_d[0]", "e[0]", "u[0]", "u_sat[0]", "y[0]"]
    assert [s.name for s in loop.syslist] == SUBSYSTEMS
    assert loop.dt == 0.002
    assert loop.ninputs == 0
    assert loop.nstates == 11      # 9 controller states + p, v
    assert mc.LOOP_OUTPUTS == ("p", "v", "p_d", "e", "u", "u_sat", "y")
    assert set(mc.build_blocks(Scenario())) == set(SUBSYSTEMS)


def test_initial_state_is_at_rest_at_the_start():
    sc = Scenario(trajectory=mc.Trajectory((0.002,), (mc.Segment((0.004,), 1.0),)))
    loop = mc.build_loop(sc)
    x0 = mc.initial_state(sc, loop)
    assert x0.shape == (loop.nstates,)
    # controller: y1, y2, y3 = start; u1, us1, integral = 0; zv = start; za, a1 = 0; plant: p, v
    np.testing.assert_array_equal(x0, [0.002, 0.002, 0.002, 0.0, 0.0, 0.0, 0.002, 0.0, 0.0, 0.002, 0.0])


def test_loop_sample_time_follows_the_scenario():
    sc = Scenario().updated({"simulation.sample_time": 0.001})
    assert mc.build_loop(sc).dt == 0.001


@pytest.mark.parametrize("fn", [mc.build_loop, mc.simulate])
def test_unknown_keyword_rejected(fn):
    # Settings are scenario keys (Scenario.updated), never keywords: Python itself refuses them.
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'seed'"):
        fn(Scenario(), seed=1)


def test_fig_3_5b_reproduced(thesis_run):
    response, m, sc = thesis_run                      # SimulationResult unpacks
    assert sc == Scenario()
    assert response.time.shape == (2501,)
    np.testing.assert_allclose(response.time, sc.simulation.times, rtol=0, atol=1e-12)
    # Thesis Fig. 3-5b: transient peak 0.28 mm; hold band -0.076 ... 0.06 mm.
    assert m["transient_peak_mm"] == pytest.approx(0.28, abs=0.04)
    assert m["hold_min_mm"] == pytest.approx(-0.076, abs=0.02)
    assert m["hold_max_mm"] == pytest.approx(0.06, abs=0.02)
    assert m["diverged"] is False and m["wall_contact"] is False
    assert m["saturated_fraction"] == 0.0
    # Reading 8: the bead first sinks under its weight, so the early error is positive.
    e = mc.signal(response, "e")[0]
    assert e[1] > 0 and e[np.argmax(np.abs(e[:750]))] > 0
    # Eq. 3-15: lifting against the peak flow needs at least 63.5 mT/m; the peak command is above
    # that (the bead also accelerates) but of the same order, not the runaway of an unstable loop.
    assert 0.0635 < m["max_abs_u"] < 0.1


def test_response_signals_are_consistent(thesis_run):
    r = thesis_run.response
    p, p_d, e = mc.signal(r, "p"), mc.signal(r, "p_d"), mc.signal(r, "e")
    assert p.shape == p_d.shape == e.shape == (1, 2501)
    np.testing.assert_array_equal(e, p_d - p)
    # No noise: y = p. No limit: u_sat = u.
    np.testing.assert_array_equal(mc.signal(r, "y"), p)
    np.testing.assert_array_equal(mc.signal(r, "u_sat"), mc.signal(r, "u"))
    # p_d is the trajectory.
    np.testing.assert_allclose(p_d, evaluate_trajectory(thesis_run.scenario.trajectory, r.time)[0],
                               rtol=0, atol=1e-15)
    # The metrics are those of the response.
    from mrcontrol.single_run import scenario_metrics
    again = scenario_metrics(thesis_run.scenario, r.time, p_d, p, mc.signal(r, "u_sat"))
    assert again == thesis_run.metrics
    # Without the vessel geometry compute_metrics uses the thesis's 0.7 mm rule: the same up to rounding.
    plain = mc.compute_metrics(r.time, p_d, p, mc.signal(r, "u_sat"), thesis_run.scenario.trajectory.boundaries, None)
    assert plain["min_wall_clearance_mm"] == pytest.approx(again["min_wall_clearance_mm"], rel=1e-12)
    assert {k: v for k, v in plain.items() if k != "min_wall_clearance_mm"} == \
        {k: v for k, v in again.items() if k != "min_wall_clearance_mm"}


def test_signal_selects_exact_names():
    class R:
        output_labels = ["p[0]", "p[1]", "p_d[0]", "p_d[1]", "u[0]", "u[1]", "u_sat[0]", "u_sat[1]"]
        outputs = np.arange(16.0).reshape(8, 2)
    np.testing.assert_array_equal(mc.signal(R, "p"), [[0, 1], [2, 3]])
    np.testing.assert_array_equal(mc.signal(R, "u"), [[8, 9], [10, 11]])
    np.testing.assert_array_equal(mc.signal(R, "u_sat"), [[12, 13], [14, 15]])


NOISY = {"sensor.noise": "uniform", "simulation.duration": 0.2}


def test_same_seed_same_result_with_noise():
    a = mc.simulate(Scenario().updated({**NOISY, "simulation.seed": 5}))
    b = mc.simulate(Scenario().updated({**NOISY, "simulation.seed": 5}))
    c = mc.simulate(Scenario().updated({**NOISY, "simulation.seed": 6}))
    for name in ("p", "y", "u"):
        np.testing.assert_array_equal(mc.signal(a.response, name), mc.signal(b.response, name))
    np.testing.assert_equal(a.metrics, b.metrics)      # NaN hold window (0.2 s run) compares equal
    assert not np.array_equal(mc.signal(a.response, "y"), mc.signal(c.response, "y"))
    assert not np.array_equal(mc.signal(a.response, "p"), mc.signal(c.response, "p"))
    # y - p is the seeded noise table, sample by sample, within ±0.1 mm.
    n = mc.signal(a.response, "y") - mc.signal(a.response, "p")
    table = noise_table(a.scenario.sensor, 101, 1, np.random.default_rng(5))
    np.testing.assert_allclose(n, table, rtol=0, atol=1e-17)
    assert np.max(np.abs(n)) <= 1e-4


def test_loop_equals_the_pure_functions_stepped_by_hand():
    # Every block on: noise, a saturating limit, the disturbance, both anti-windups. The loop must
    # be exactly the composition of the pure functions, one sample at a time.
    sc = Scenario().updated({
        "simulation.duration": 0.3, "simulation.seed": 11, "sensor.noise": "uniform",
        "actuator.u_max": 0.03, "disturbance.force": -2.5e-6, "disturbance.start": 0.1,
        "controller.tdc_antiwindup": True, "controller.Kaw": 2.0,
    })
    res = mc.simulate(sc)
    sim = sc.simulation
    L, N = sim.sample_time, sim.n_steps
    noise = noise_table(sc.sensor, N + 1, 1, np.random.default_rng(sim.seed))
    k = plant_constants(sc.bead, sc.blood, sc.up)
    g = control_gains(sc.controller)
    p, v = np.zeros(1), np.zeros(1)
    y1 = y2 = y3 = np.zeros(1)
    u1 = us1 = integral = np.zeros(1)
    zv, za, a1 = np.zeros(1), np.zeros(1), np.zeros(1)
    ps, us = [], []
    for i in range(N + 1):
        t = i * L
        y = p + noise[:, i]
        p_d, v_d, a_d = evaluate_trajectory(sc.trajectory, t)
        state = ControllerState(y1, y2, y3, u1, us1, integral, zv, za, a1)
        u, integral, zv, za, a1 = controller_law(y, Reference(p_d, v_d, a_d), state, g, L)
        u_sat = saturate(u, 0.03)
        ps.append(p[0])
        us.append(u_sat[0])
        v_f = sc.flow(t) * sc.flow_direction
        d = disturbance_force(t, -2.5e-6, 0.1) * sc.up
        p, v = rk4_hold_step(p, v, u_sat, v_f, d, k, L, sim.substeps)
        y1, y2, y3, u1, us1 = y, y1, y2, u, u_sat
    np.testing.assert_allclose(mc.signal(res.response, "p")[0], ps, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(mc.signal(res.response, "u_sat")[0], us, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(us)) == pytest.approx(0.03)          # the limit was reached
    assert 0.0 < res.metrics["saturated_fraction"] < 1.0


def test_2_axis_scenario_builds_and_runs():
    # The thesis's 2-D move runs up a vessel inclined at 45 degrees (Fig. 3-19).
    sc = scenario_from_dict({"trajectory": {"preset": "thesis-2d"}, "simulation": {"duration": 1.5},
                             "vessel": {"direction": [1.0, 1.0]}})
    loop = mc.build_loop(sc)
    assert loop.output_labels == [f"{s}[{i}]" for s in mc.LOOP_OUTPUTS for i in range(2)]
    assert loop.nstates == 22
    res = mc.simulate(sc)
    r = res.response
    assert r.time.shape == (751,)
    p, p_d = mc.signal(r, "p"), mc.signal(r, "p_d")
    assert p.shape == (2, 751)
    np.testing.assert_array_equal(mc.signal(r, "e"), p_d - p)
    # Reaches (10, 10) mm without touching the wall.
    np.testing.assert_allclose(p[:, -1], [0.01, 0.01], atol=3e-4)
    m = res.metrics
    assert m["diverged"] is False and m["wall_contact"] is False
    e = np.hypot(*(p_d - p)) * 1e3
    assert m["peak_abs_error_mm"] == pytest.approx(e.max(), rel=1e-12)
    # Only z carries the weight: the z error is the larger one.
    assert np.max(np.abs(p_d[1] - p[1])) > np.max(np.abs(p_d[0] - p[0]))


def test_diverging_run_is_reported_not_raised():
    sc = Scenario().updated({"controller.law": "tdc", "controller.Gbar": 0.02,
                             "simulation.duration": 0.2})
    res = mc.simulate(sc)
    assert res.metrics["diverged"] is True
    assert res.metrics["wall_contact"] is True
    assert res.metrics["peak_abs_error_mm"] > 10.0


def test_error_block_lives_in_blocks_and_diagram_re_exports_it():
    diagram = importlib.import_module("mrcontrol.closed_loop")
    from mrcontrol.blocks import error
    assert (diagram.error_block, diagram.error_kernel) == (error.error_block, error.error_kernel)
    err = error.error_block(2, name="e2")
    assert (err.name, err.dt, err.nstates) == ("e2", None, 0)
    np.testing.assert_array_equal(err.output(0.0, [], np.array([0.01, -0.02, 0.004, 0.005])), [0.006, -0.025])


@pytest.mark.parametrize("placement, feed, extra", [
    ("none", "sensor.y", []),
    ("velocity", "sensor.y", []),
    ("feedback", "yfilt.y_f", [["yfilt.y", "sensor.y"]]),
    ("command", "sensor.y", [["ufilt.u", "ctrl.u"]]),
    ("kalman", "kf.p_hat", [["kf.y", "sensor.y"], ["ctrl.v_hat", "kf.v_hat"], ["ctrl.a_hat", "kf.a_hat"]]),
    ("observer", "obs.p_hat", [["obs.y", "sensor.y"], ["ctrl.v_hat", "obs.v_hat"], ["ctrl.a_hat", "obs.a_hat"],
                               ["obs.u_sat", "sat.u_sat"]]),
])
def test_loop_connections_per_placement(placement, feed, extra):
    diagram = importlib.import_module("mrcontrol.closed_loop")
    conns = diagram.loop_connections(placement)
    assert len(conns) == 14 + len(extra)
    assert ["ctrl.y", feed] in conns and conns[14:] == extra
    assert diagram._connections is diagram.loop_connections


def test_scenario_kalman_design_is_the_kalman_blocks_start():
    diagram = importlib.import_module("mrcontrol.closed_loop")
    sc = Scenario().updated({"filter.placement": "kalman"})
    kf = diagram.scenario_kalman_design(sc)
    assert kf.F[0].tolist() == [1.0, 0.002, 2e-06]
    x0 = mc.initial_state(sc, mc.build_loop(sc))
    assert kf.P.shape == (3, 3) and np.all(np.isin(kf.P.ravel(), x0))     # P_0 enters the Kalman block's state
    assert diagram._kalman is diagram.scenario_kalman_design
    with pytest.raises(mc.ParameterError, match=r"^scenario_kalman_design\(scenario='kalman'\): must be a Scenario"):
        diagram.scenario_kalman_design("kalman")
