"""Issue 12: parameters through python-control's ``params``.

Every block declares its parameters under the scenario's dotted keys; ``loop.params`` lists them with
the scenario's values; ``control.input_output_response``, ``control.linearize`` and
``control.find_operating_point`` honour a ``params=`` dict; the batched runner takes per-member values.
Each check compares against the independent path: a loop rebuilt from the scenario with the value changed
(``Scenario.updated``), or a hand calculation.
"""

import dataclasses

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.errors import ParameterError, UnknownKeyError
from mrcontrol.studies import linear_analysis as la

SHORT = {"simulation.duration": 1.0}

#: The parameters of the default loop (placement "none"): every value a batch member may change.
DEFAULT_PARAMS = {
    "actuator.u_max", "bead.density", "bead.magnetization", "bead.radius", "blood.density",
    "blood.drag_scale", "blood.flow.amplitude", "blood.flow.frequency", "blood.flow.mean",
    "blood.viscosity", "controller.Gbar", "controller.Kaw", "controller.Kd", "controller.Kp",
    "controller.Ktsm", "controller.gamma", "controller.lam", "controller.law", "controller.tdc_antiwindup",
    "disturbance.force", "disturbance.start", "sensor.amplitude", "sensor.noise", "simulation.seed",
}

#: Keys that are structure, never parameters.
STRUCTURE = ("simulation.sample_time", "simulation.duration", "simulation.substeps", "simulation.axes",
             "filter.placement", "controller.acceleration_estimate", "actuator.limit", "trajectory.start",
             "vessel.radius", "vessel.direction", "filter.initial_covariance")


@pytest.mark.parametrize("placement, extra", [
    ("none", set()),
    ("feedback", {"filter.time_constant"}),
    ("command", {"filter.time_constant"}),
    ("velocity", {"filter.time_constant"}),
    ("acceleration", {"filter.time_constant"}),
    ("kalman", {"filter.measurement_variance", "filter.process_noise"}),
])
def test_loop_params_are_the_scenarios_parameter_keys(placement, extra):
    sc = mr.Scenario().updated({"filter.placement": placement})
    loop = mr.build_loop(sc)
    assert set(loop.params) == DEFAULT_PARAMS | extra
    assert not set(loop.params) & set(STRUCTURE)


def test_loop_params_hold_the_scenarios_values():
    sc = mr.presets.NOISE_SCENARIO.updated({"bead.radius": 2e-4, "actuator.u_max": 0.05,
                                                    "simulation.seed": 11})
    loop = mr.build_loop(sc)
    assert loop.params == mr.scenario_params(sc, loop.params)
    assert (loop.params["controller.Gbar"], loop.params["bead.radius"], loop.params["simulation.seed"]) == \
        (sc.controller.Gbar, 2e-4, 11)


def test_scenario_params_refuses_a_name_that_is_not_a_scenario_key():
    with pytest.raises(UnknownKeyError, match=r"parameter 'coil\.tau': not a key of the scenario"):
        mr.scenario_params(mr.Scenario(), ["controller.Gbar", "coil.tau"])


# The params path equals the rebuilt loop: (placement, changes). X0 comes from the changed scenario
# (the Kalman P_0 depends on R, which the sensor's noise sets).
PARAMS_CASES = [
    ("none", {"controller.Gbar": 0.0006}),
    ("none", {"blood.viscosity": 0.004, "bead.radius": 2e-4, "bead.density": 6000.0}),
    ("none", {"actuator.u_max": 0.07, "controller.law": "tdc", "controller.tdc_antiwindup": True}),
    ("none", {"blood.flow.mean": 0.03, "blood.flow.amplitude": 0.0, "disturbance.force": -2.5e-6}),
    ("feedback", {"filter.time_constant": 0.005, "sensor.noise": "uniform", "simulation.seed": 4}),
    ("command", {"filter.time_constant": 0.02, "controller.Ktsm": 370.0}),
    ("velocity", {"filter.time_constant": 0.004, "sensor.noise": "gaussian", "sensor.amplitude": 5e-5}),
    ("acceleration", {"controller.gamma": 0.8, "controller.lam": 20.0}),
    ("kalman", {"filter.process_noise": 1e4, "sensor.noise": "uniform", "simulation.seed": 2}),
    ("kalman", {"filter.measurement_variance": 1e-9}),
]


@pytest.mark.parametrize("placement, changes", PARAMS_CASES)
def test_input_output_response_with_params_equals_the_rebuilt_scenario(placement, changes):
    sc = mr.Scenario().updated({**SHORT, "filter.placement": placement})
    changed = sc.updated(changes)
    loop = mr.build_loop(sc)
    resp = control.input_output_response(loop, sc.simulation.times, 0, mr.initial_state(changed, loop),
                                         params=changes)
    ref = mr.simulate(changed).response
    moved = np.max(np.abs(mr.signal(ref, "p") - mr.signal(mr.simulate(sc).response, "p")))
    assert moved > 1e-7                                  # the change matters
    np.testing.assert_allclose(mr.signal(resp, "p"), mr.signal(ref, "p"), rtol=0, atol=1e-9)
    np.testing.assert_allclose(mr.signal(resp, "u_sat"), mr.signal(ref, "u_sat"), rtol=0, atol=1e-9)


def test_the_issue_example_fig_3_5b_with_gbar_0_0006():
    sc = mr.Scenario()
    loop = mr.build_loop(sc)
    resp = control.input_output_response(loop, sc.simulation.times, 0, mr.initial_state(sc, loop),
                                         params={"controller.Gbar": 0.0006})
    ref = mr.simulate(sc.updated({"controller.Gbar": 0.0006})).response
    assert np.max(np.abs(mr.signal(resp, "p") - mr.signal(ref, "p"))) <= 1e-9
    # and the loop's own values are back for a call without params
    again = control.input_output_response(loop, sc.simulation.times, 0, mr.initial_state(sc, loop))
    assert np.max(np.abs(mr.signal(again, "p") - mr.signal(mr.simulate(sc).response, "p"))) <= 1e-9


@pytest.mark.parametrize("key, value, pattern", [
    ("blood.viscosity", -1.0, r"blood\.viscosity = -1\.0: must be >= 1e-06 and <= 1e\+06"),
    ("controller.gamma", 1.5, r"controller\.gamma = 1\.5: must be > 0 and < 1"),
    ("controller.law", "pid", r"controller\.law = 'pid'"),
    ("actuator.u_max", 0.0, r"actuator\.u_max = 0\.0: must be > 0"),
    ("simulation.seed", -3, r"simulation\.seed = -3: must be >= 0"),
])
def test_a_bad_value_through_params_is_refused_naming_the_field(key, value, pattern):
    sc = mr.Scenario().updated({"simulation.duration": 0.01})
    loop = mr.build_loop(sc)
    with pytest.raises(ParameterError, match=pattern):
        control.input_output_response(loop, sc.simulation.times, 0, mr.initial_state(sc, loop),
                                      params={key: value})


def test_linearize_honours_params():
    h = la.hover_scenario(mr.Scenario().updated({"controller.Ktsm": 0.0}))
    loop, xeq = la.operating_point(h)
    lin = control.linearize(loop, xeq, [], params={"controller.Gbar": 0.003}, eps=la.LINEARIZE_EPS)
    ref = control.linearize(mr.build_loop(h.updated({"controller.Gbar": 0.003})), xeq, [], eps=la.LINEARIZE_EPS)
    base = control.linearize(loop, xeq, [], eps=la.LINEARIZE_EPS)
    assert np.max(np.abs(np.asarray(lin.A) - np.asarray(base.A))) > 1e-3       # Ḡ moves the loop
    np.testing.assert_array_equal(np.asarray(lin.A), np.asarray(ref.A))


def test_find_operating_point_honours_params():
    # The hover command balances weight and the drag of the steady flow: a slower flow and a lighter
    # bead need less. The search with params is the search on the rebuilt loop, step for step, and a
    # second search from the first one's answer lands on the hand-computed trim.
    h = la.hover_scenario(mr.Scenario().updated({"controller.law": "tdc"}))
    loop, xeq = la.operating_point(h)
    changes = {"blood.flow.mean": 0.02, "bead.density": 6000.0}
    rebuilt = mr.build_loop(h.updated(changes))
    want = la.trim_command(h.updated(changes))[0]
    assert want < 0.9 * la.trim_command(h)[0]
    first = np.asarray(control.find_operating_point(loop, xeq, [], params=changes).states)
    np.testing.assert_array_equal(first, np.asarray(control.find_operating_point(rebuilt, xeq, []).states))
    found = dict(zip(loop.state_labels, np.asarray(control.find_operating_point(loop, first, [],
                                                                                params=changes).states)))
    assert found["ctrl_us1[0]"] == pytest.approx(want, rel=1e-9)
    assert found["plant_v[0]"] == pytest.approx(0.0, abs=1e-12)


def test_the_gbar_bisection_builds_the_loop_once(monkeypatch):
    h = la.hover_scenario(mr.Scenario().updated({"controller.law": "tdc"}))
    calls = []
    from mrcontrol.studies.linear import operating_point as op  # where operating_point builds the loop
    real = op.build_loop
    monkeypatch.setattr(op, "build_loop", lambda sc: calls.append(sc) or real(sc))
    g = la.gbar_critical(h, tol=1e-5)
    assert len(calls) == 1
    # the limit sits where the spectral radius of the rebuilt loop crosses 1
    below, above = (la.spectral_radius(h.updated({"controller.Gbar": x})) for x in (g - 2e-5, g + 2e-5))
    assert below < 1.0 < above


def test_the_batched_runner_takes_per_member_values():
    sc = mr.Scenario().updated(SHORT)
    loop = mr.build_loop(sc)
    radii = [1.5e-4, 3e-4, 4.5e-4]
    res = mr.batch_response(loop, sc.simulation.times, mr.initial_state(sc, loop),
                            params={"bead.radius": radii, "controller.Gbar": 0.0008}, record=["p"])
    for i, r in enumerate(radii):
        ref = mr.simulate(sc.updated({"bead.radius": r, "controller.Gbar": 0.0008})).response
        np.testing.assert_allclose(res.signals["p"][:, i], mr.signal(ref, "p"), rtol=0, atol=1e-9)


@pytest.mark.parametrize("params, pattern", [
    ({"controller.Gbr": 0.002}, r"params: unknown parameter 'controller\.Gbr' \(did you mean 'controller\.Gbar'"),
    ([{}, {"blood.viscosty": 0.004}], r"params\[1\]: unknown parameter 'blood\.viscosty' \(did you mean "
                                      r"'blood\.viscosity'"),
    ({"simulation.sample_time": 0.001},
     r"unknown parameter 'simulation\.sample_time'.*; the loop's parameters are in loop\.params"),
])
def test_an_unknown_parameter_name_is_refused(params, pattern):
    sc = mr.Scenario().updated({"simulation.duration": 0.01})
    loop = mr.build_loop(sc)
    with pytest.raises(UnknownKeyError, match=pattern):
        mr.batch_response(loop, sc.simulation.times, mr.initial_state(sc, loop), params=params)


def test_structure_stays_out_of_params_and_a_batch_refuses_to_mix_it():
    a = mr.Scenario().updated(SHORT)
    b = dataclasses.replace(a, controller=dataclasses.replace(a.controller, acceleration_estimate="central"))
    with pytest.raises(ParameterError, match=r"scenarios\[1\]: differs from scenarios\[0\] in structure"):
        mr.simulate_batch([a, b])
