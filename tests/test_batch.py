"""The batched runner: plan() over an interconnection, run_kernels, simulate_batch against simulate()."""

import warnings

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mrcontrol as mc
from mrcontrol.batch import plan, run_kernels, simulate_batch
from mrcontrol.blocks.kernel import Kernel, io_block
from mrcontrol.closed_loop import KALMAN_OUTPUTS, LOOP_OUTPUTS
from mrcontrol.errors import AlgebraicLoopError, ParameterError
from mrcontrol.scenario import Scenario, scenario_from_dict

L = 0.002
D = 1.6          # s: past the end of the first segment (1.5 s), so the hold metrics have samples

# --------------------------------------------------------------------------------------------------
# simulate_batch equals simulate, member by member
# --------------------------------------------------------------------------------------------------

NOISY = {"sensor.noise": "uniform", "simulation.seed": 7}
AGREEMENT = [
    # name, TOML-shaped changes; members of one structure are batched together (see the fixture)
    ("default", {}),
    ("fig-3-12b-noise", {**NOISY, "controller.Gbar": 0.0002, "controller.Ktsm": 370.0}),
    ("placement-none-noise", {**NOISY, "filter.placement": "none"}),
    ("placement-feedback", {**NOISY, "filter.placement": "feedback", "filter.time_constant": 0.01}),
    ("placement-command", {**NOISY, "filter.placement": "command", "filter.time_constant": 0.01,
                           "controller.Gbar": 0.0005, "controller.Ktsm": 100.0}),
    ("placement-velocity", {**NOISY, "filter.placement": "velocity", "filter.time_constant": 0.005}),
    ("placement-acceleration", {**NOISY, "filter.placement": "acceleration", "filter.time_constant": 0.005,
                                "controller.Gbar": 0.0005, "controller.Ktsm": 150.0}),
    ("placement-kalman", {**NOISY, "filter.placement": "kalman", "controller.Gbar": 0.0002,
                          "controller.Ktsm": 370.0}),
    ("saturating-antiwindup", {"actuator.u_max": 0.07, "disturbance.force": -2.5e-6,
                               "controller.tdc_antiwindup": True, "controller.Kaw": 2.0}),
    ("tdc-gbar-0.004", {"controller.law": "tdc", "controller.Gbar": 0.004}),
    ("thesis-2d", {"trajectory.preset": "thesis-2d", "simulation.duration": 1.5}),
]


def _scenario(changes):
    changes = dict(changes)
    if "trajectory.preset" in changes:             # a preset replaces the trajectory (and the axes)
        sc = Scenario().updated({"trajectory.preset": changes.pop("trajectory.preset")})
        return sc.updated(changes)
    return Scenario().updated({"simulation.duration": D, **changes})


def _record(sc):
    return LOOP_OUTPUTS + (KALMAN_OUTPUTS if sc.filter.placement == "kalman" else ())


@pytest.fixture(scope="module")
def agreement_runs():
    """name -> (member index, BatchResult, SimulationResult); one batch per structure."""
    scs = {name: _scenario(ch) for name, ch in AGREEMENT}
    groups = {}
    for name, sc in scs.items():
        groups.setdefault((sc.filter.placement, sc.axes, sc.simulation.duration), []).append(name)
    out = {}
    for names in groups.values():
        batch = simulate_batch([scs[n] for n in names], record=_record(scs[names[0]]))
        for i, n in enumerate(names):
            out[n] = (i, batch, mc.simulate(scs[n], engine="python-control"))
    return out


@pytest.mark.slow
def test_agreement_table_batches_several_members_together(agreement_runs):
    # The five placement-"none" 1-D scenarios ran as one batch of five.
    assert agreement_runs["default"][1] is agreement_runs["tdc-gbar-0.004"][1]
    assert len(agreement_runs["default"][1].scenarios) == 5


@pytest.mark.parametrize("name, changes", AGREEMENT, ids=[a[0] for a in AGREEMENT])
def test_batch_member_equals_simulate(agreement_runs, name, changes):
    i, batch, single = agreement_runs[name]
    sc = single.scenario
    assert batch.scenarios[i] == sc
    r = single.response
    np.testing.assert_allclose(batch.time, r.time, rtol=0, atol=1e-12)
    n_t = sc.simulation.n_steps + 1
    for sig in _record(sc):
        b = batch.signals[sig][:, i]
        assert b.shape == (sc.n_axes, n_t)
        # Every output (m, m/s, T/m, m/s²) to 1e-9; measured: identical to the last bit.
        np.testing.assert_allclose(b, mc.signal(r, sig), rtol=0, atol=1e-9, err_msg=sig)
    # The criterion of the issue, stated as it is: p within 1e-9 m, u_sat within 1e-9 T/m.
    assert np.max(np.abs(batch.signals["p"][:, i] - mc.signal(r, "p"))) < 1e-9
    assert np.max(np.abs(batch.signals["u_sat"][:, i] - mc.signal(r, "u_sat"))) < 1e-9
    assert set(batch.metrics) == set(single.metrics)
    for key, value in single.metrics.items():
        got = batch.metrics[key][i]
        if isinstance(value, bool):
            assert bool(got) is value, key
        else:
            np.testing.assert_allclose(got, value, rtol=1e-9, atol=0, equal_nan=True, err_msg=key)
    assert single.metrics["diverged"] is False


def test_agreement_cases_exercise_what_they_claim(agreement_runs):
    # Guard the table: the saturating case does saturate, the noisy cases are noisy, 2-D has two axes.
    i, b, s = agreement_runs["saturating-antiwindup"]
    assert s.metrics["saturated_fraction"] > 0.0
    i, b, s = agreement_runs["placement-kalman"]
    y, p = mc.signal(s.response, "y"), mc.signal(s.response, "p")
    assert 5e-5 < np.max(np.abs(y - p)) <= 1e-4
    assert agreement_runs["thesis-2d"][1].signals["p"].shape == (2, 1, 751)


# --------------------------------------------------------------------------------------------------
# Per-member parameters
# --------------------------------------------------------------------------------------------------

MEMBERS = [
    {},
    {"controller.Gbar": 0.0005, "simulation.seed": 1, "actuator.u_max": 0.07},
    {"blood.viscosity": 6e-3, "disturbance.force": -2.5e-6, "simulation.seed": 2},
    {"controller.Gbar": 0.002, "actuator.u_max": 0.075, "blood.viscosity": 4e-3,
     "disturbance.force": 1e-6, "simulation.seed": 3},
]


@pytest.fixture(scope="module")
def member_runs():
    scs = [Scenario().updated({"sensor.noise": "uniform", "simulation.duration": D, **m}) for m in MEMBERS]
    rec = ("p", "u_sat", "u", "y", "e", "v")
    return scs, simulate_batch(scs, record=rec), [simulate_batch([s], record=rec) for s in scs]


@pytest.mark.parametrize("i", range(len(MEMBERS)))
def test_each_member_equals_itself_alone(member_runs, i):
    scs, batch, alone = member_runs
    for sig, arr in alone[i].signals.items():
        np.testing.assert_allclose(batch.signals[sig][:, i], arr[:, 0], rtol=1e-12, atol=1e-18, err_msg=sig)
    for key, arr in alone[i].metrics.items():
        np.testing.assert_allclose(batch.metrics[key][i], arr[0], rtol=1e-12, equal_nan=True, err_msg=key)


def test_members_really_differ(member_runs):
    scs, batch, _ = member_runs
    assert scs[0].actuator.u_max is None and scs[1].actuator.u_max == 0.07
    sat = batch.metrics["saturated_fraction"]
    assert sat[0] == 0.0 and sat[1] > 0.0 and sat[3] > 0.0      # no limit → never saturated
    assert np.max(np.abs(batch.signals["u_sat"][:, 1])) == pytest.approx(0.07, rel=1e-12)
    assert np.max(np.abs(batch.signals["u_sat"][:, 3])) == pytest.approx(0.075, rel=1e-12)
    p = batch.signals["p"][0]
    for a in range(len(MEMBERS)):
        for b in range(a + 1, len(MEMBERS)):
            assert np.max(np.abs(p[a] - p[b])) > 1e-6
    # Each member's noise is its own seed's.
    n = batch.signals["y"] - batch.signals["p"]
    for a in range(len(MEMBERS)):
        table = mc.noise_table(scs[a].sensor, scs[a].simulation.n_steps + 1, 1,
                               np.random.default_rng(scs[a].simulation.seed))
        np.testing.assert_allclose(n[:, a], table, rtol=0, atol=1e-17)


def test_one_member_equals_simulate(member_runs):
    scs, batch, _ = member_runs
    single = mc.simulate(scs[3], engine="python-control")
    np.testing.assert_allclose(batch.signals["p"][:, 3], mc.signal(single.response, "p"), rtol=0, atol=1e-9)
    np.testing.assert_allclose(batch.signals["u_sat"][:, 3], mc.signal(single.response, "u_sat"),
                               rtol=0, atol=1e-9)


@settings(max_examples=15)
@given(params=st.lists(st.tuples(st.floats(0.0002, 0.003), st.integers(0, 50),
                                 st.one_of(st.none(), st.floats(0.05, 0.2)), st.floats(3e-3, 7e-3),
                                 st.floats(-5e-6, 5e-6), st.floats(0.002, 0.1)),
                       min_size=1, max_size=4))
def test_batch_of_random_members_equals_each_alone(params):
    # Short runs (0.05 s) through the Kalman-free command filter, with every per-member value varied.
    scs = [Scenario().updated({"simulation.duration": 0.05, "sensor.noise": "uniform",
                               "filter.placement": "command", "disturbance.start": 0.02,
                               "controller.Gbar": g, "simulation.seed": seed, "actuator.u_max": u_max,
                               "blood.viscosity": eta, "disturbance.force": d, "filter.time_constant": tc})
           for g, seed, u_max, eta, d, tc in params]
    batch = simulate_batch(scs, record=("p", "u_sat"))
    for i, sc in enumerate(scs):
        alone = simulate_batch([sc], record=("p", "u_sat"))
        for sig in ("p", "u_sat"):
            np.testing.assert_allclose(batch.signals[sig][:, i], alone.signals[sig][:, 0], rtol=1e-12, atol=1e-18)


# --------------------------------------------------------------------------------------------------
# Structure
# --------------------------------------------------------------------------------------------------

def _dur(d):
    return Scenario().updated({"simulation.duration": d})


@pytest.mark.parametrize("scenarios, pattern", [
    ([_dur(0.1), _dur(0.1).updated({"filter.placement": "feedback"})],
     r"scenarios\[1\]: differs from scenarios\[0\] in structure"),
    ([_dur(0.1), _dur(0.1).updated({"controller.Gbar": 0.002}),
      _dur(0.1).updated({"filter.placement": "kalman"})],
     r"scenarios\[2\]: differs from scenarios\[0\] in structure"),
    ([_dur(1.5), scenario_from_dict({"trajectory": {"preset": "thesis-2d"}, "simulation": {"duration": 1.5}})],
     r"scenarios\[1\]: differs from scenarios\[0\] in structure"),
    ([_dur(0.1), _dur(0.1), _dur(0.1), _dur(0.2)], r"scenarios\[3\]: differs from scenarios\[0\] in structure"),
    ([], r"scenarios = \[\]: need at least one scenario"),
], ids=["placement", "placement-at-2", "axes", "duration", "empty"])
def test_structure_mismatch_rejected(scenarios, pattern):
    with pytest.raises(ParameterError, match=pattern):
        simulate_batch(scenarios)


def test_a_single_scenario_is_a_batch_of_one():
    sc = _dur(0.1)
    r = simulate_batch(sc)
    assert r.signals["p"].shape == (1, 1, 51)
    assert r.scenarios == [sc]
    assert r.metrics["peak_abs_error_mm"].shape == (1,)


@pytest.mark.parametrize("scenarios, pattern", [
    ("run.toml", r"^scenarios = 'run\.toml': must be a Scenario or a list of them$"),
    (b"run.toml", r"^scenarios = b'run\.toml': must be a Scenario or a list of them$"),
    (None, r"^scenarios = None: must be a Scenario or a list of them$"),
    (3, r"^scenarios = 3: must be a Scenario or a list of them$"),
    ([_dur(0.02), "run.toml"], r"^scenarios\[1\] = 'run\.toml': must be a Scenario \(read a TOML file with "
                               r"mrcontrol\.load_scenario first\)$"),
    ([{"simulation": {"duration": 0.02}}], r"^scenarios\[0\] = \{'simulation': .*\}: must be a Scenario"),
], ids=["str", "bytes", "none", "number", "path-in-list", "dict-in-list"])
def test_scenarios_that_are_not_scenarios_are_refused(scenarios, pattern):
    with pytest.raises(ParameterError, match=pattern):
        simulate_batch(scenarios)


@pytest.mark.parametrize("record, pattern", [
    ("p", r"^record = 'p': must be a list of signal names, e\.g\. \['p'\]$"),
    (None, r"^record = None: must be a list of signal names, e\.g\. \['p'\]$"),
    (["p", 3], r"^record = \['p', 3\]: must be a list of signal names \(strings\)$"),
    ("generator", r"^record = \['y', None\]: must be a list of signal names \(strings\)$"),
], ids=["str", "none", "number-in-list", "none-in-generator"])
def test_record_that_is_not_a_list_of_names_is_refused(record, pattern):
    if record == "generator":               # made per run: a generator in the table is used up by the first
        record = (s for s in ["y", None])
    with pytest.raises(ParameterError, match=pattern):
        simulate_batch(_dur(0.02), record=record)


def test_scenarios_and_record_may_be_any_iterable():
    # A generator of scenarios and a generator of names are read once, in order.
    scs = [_dur(0.02), _dur(0.02).updated({"controller.Gbar": 0.002})]
    r = simulate_batch((s for s in scs), record=(n for n in ["y", "e"]))
    assert r.scenarios == scs
    assert list(r.signals) == ["y", "e", "p", "p_d", "u_sat"]
    assert r.signals["y"].shape == (1, 2, 11)


# --------------------------------------------------------------------------------------------------
# plan()
# --------------------------------------------------------------------------------------------------

ALWAYS = [("noise", "sensor"), ("plant", "sensor"), ("traj", "ctrl"), ("ctrl", "sat"), ("traj", "err"),
          ("plant", "err")]


@pytest.mark.parametrize("placement, before", [
    ("none", [("sensor", "ctrl")]),
    ("velocity", [("sensor", "ctrl")]),
    ("acceleration", [("sensor", "ctrl")]),
    ("feedback", [("sensor", "yfilt"), ("yfilt", "ctrl")]),
    ("command", [("sensor", "ctrl"), ("ctrl", "ufilt"), ("ufilt", "sat")]),
    ("kalman", [("sensor", "kf"), ("kf", "ctrl")]),
])
def test_plan_orders_blocks_by_feedthrough(placement, before):
    loop = mc.build_loop(Scenario().updated({"filter.placement": placement}))
    p = plan(loop)
    order = [b.name for b in p.blocks]
    assert sorted(order) == sorted(s.name for s in loop.syslist)
    for a, b in ALWAYS + before:
        assert order.index(a) < order.index(b), (a, b, order)
    # The plant has no feedthrough: it is computed from its state before the sensor, although it is
    # listed after it in the interconnection.
    names = [s.name for s in loop.syslist]
    assert names.index("plant") > names.index("sensor")
    assert (p.n_states, p.n_inputs, p.n_outputs) == (loop.nstates, sum(s.ninputs for s in loop.syslist),
                                                     sum(s.noutputs for s in loop.syslist))
    assert list(p.output_labels) == list(loop.output_labels)


def _gain_kernel(k):
    return Kernel(inputs=("x[0]",), outputs=("y[0]",), output=lambda t, x, u, p: k * u)


def _delay_kernel():
    return Kernel(inputs=("x[0]",), outputs=("y[0]",), states=("s[0]",),
                  output=lambda t, x, u, p: x, update=lambda t, x, u, p: u, direct=())


def _ring(f, g, **kw):
    return control.interconnect([f, g], connections=[["f.x", "g.y"], ["g.x", "f.y"]],
                                outlist=["f.y", "g.y"], outputs=["fy[0]", "gy[0]"], **kw)


def test_static_blocks_feeding_each_other_are_an_algebraic_loop():
    f, g = io_block(_gain_kernel(2.0), name="f", dt=None), io_block(_gain_kernel(0.5), name="g", dt=None)
    loop = _ring(f, g, inplist=[])
    with pytest.raises(AlgebraicLoopError, match=r"algebraic loop through direct-feedthrough blocks: f, g"):
        plan(loop)


def test_a_block_feeding_itself_is_an_algebraic_loop():
    h = io_block(_gain_kernel(0.5), name="h", dt=None)
    loop = control.interconnect([h], connections=[["h.x", "h.y"]], inplist=[], outlist=["h.y"])
    with pytest.raises(AlgebraicLoopError, match=r"direct-feedthrough blocks: h; break it with"):
        plan(loop)


def test_a_delay_breaks_the_loop_and_the_runner_steps_it():
    # f: y = 2 x (static); g: unit delay (no feedthrough). s_{k+1} = 2 s_k from s_0 = 1: g.y = 2^k.
    f, g = io_block(_gain_kernel(2.0), name="f", dt=None), io_block(_delay_kernel(), name="g", dt=L)
    loop = _ring(f, g, inplist=[])
    p = plan(loop)
    assert [b.name for b in p.blocks] == ["g", "f"]
    t = np.arange(8) * L
    out = run_kernels(p, np.array([[1.0, 3.0]]), t)           # two members: s_0 = 1 and 3
    np.testing.assert_array_equal(out["gy"][0], [2.0 ** np.arange(8), 3 * 2.0 ** np.arange(8)])
    np.testing.assert_array_equal(out["fy"][0], 2 * out["gy"][0])
    resp = control.input_output_response(loop, t, 0, [1.0])
    np.testing.assert_array_equal(resp.outputs[1], out["gy"][0, 0])


def test_integer_initial_states_are_read_as_floats():
    # f: y = x / 2, g: unit delay; from s_0 = 1 and 3 (ints): g.y = 2^-k and 3 * 2^-k, not truncated.
    f, g = io_block(_gain_kernel(0.5), name="f", dt=None), io_block(_delay_kernel(), name="g", dt=L)
    out = run_kernels(plan(_ring(f, g, inplist=[])), np.array([[1, 3]]), np.arange(5) * L)
    np.testing.assert_array_equal(out["gy"][0], [0.5 ** np.arange(5), 3 * 0.5 ** np.arange(5)])


def test_a_diagram_with_external_inputs_takes_them_as_input_output_response_does():
    # (tests/test_control_blocks_vectorized.py checks python-control's blocks and inputs per member)
    f, g = io_block(_gain_kernel(2.0), name="f", dt=None), io_block(_delay_kernel(), name="g", dt=L)
    loop = control.interconnect([f, g], connections=[["g.x", "f.y"]], inplist=["f.x"], outlist=["g.y"])
    times = np.arange(6) * L
    u = np.arange(6.0)
    ref = control.input_output_response(loop, times, u, np.zeros(loop.nstates))
    res = mc.batch_response(loop, times, np.zeros(loop.nstates), inputs=u)
    (signal,) = res.signals.values()
    np.testing.assert_array_equal(signal[0, 0], ref.outputs)               # a SISO response: squeezed
    assert ref.outputs.tolist() == [0.0, 0.0, 2.0, 4.0, 6.0, 8.0]          # 2 u delayed by one period
    assert plan(loop).input_labels == tuple(loop.input_labels)


def test_a_subsystem_without_kernel_is_rejected():
    # a plain nlsys now runs member by member (tests/test_control_blocks.py); a nested interconnection does not
    raw = control.NonlinearIOSystem(None, lambda t, x, u, params: u, inputs=["x[0]"], outputs=["y[0]"],
                                    name="raw", dt=None)
    g = io_block(_delay_kernel(), name="g", dt=L)
    plain = control.interconnect([raw, g], connections=[["raw.x", "g.y"], ["g.x", "raw.y"]], inplist=[],
                                 outlist=["g.y"])
    assert [r.name for r in plan(plain).blocks] == ["g", "raw"]
    nested = control.interconnect([raw], inplist=["raw.x"], outlist=["raw.y"], inputs=["x[0]"], outputs=["y[0]"],
                                  name="raw")
    loop = control.interconnect([nested, g], connections=[["raw.x", "g.y"], ["g.x", "raw.y"]], inplist=[],
                                outlist=["g.y"])
    with pytest.raises(ParameterError, match=r"^block 'raw' \(InterconnectedSystem\) has no kernel, so the batched "
                       r"runner cannot step it: build it from its output and update functions with "
                       r"mrcontrol\.Kernel and mrcontrol\.io_block \(see examples/coil_lag\.py\), or run the "
                       r"loop with control\.input_output_response$"):
        plan(loop)


def test_a_kernel_override_must_match_the_subsystem():
    f, g = io_block(_gain_kernel(2.0), name="f", dt=None), io_block(_delay_kernel(), name="g", dt=L)
    loop = _ring(f, g, inplist=[])
    wrong = Kernel(inputs=("x[0]", "x[1]"), outputs=("y[0]",), output=lambda t, x, u, p: u[:1])
    with pytest.raises(ParameterError, match=r"kernel of 'f' does not match the subsystem's signal counts"):
        plan(loop, {"f": wrong})
    # A matching override is used instead of the attached kernel: gain 3 gives 3^k.
    out = run_kernels(plan(loop, {"f": _gain_kernel(3.0)}), np.array([[1.0]]), np.arange(4) * L)
    np.testing.assert_array_equal(out["gy"][0, 0], [1.0, 3.0, 9.0, 27.0])


@pytest.mark.parametrize("record, pattern", [
    (["q"], r"record: 'q' is not an output of the loop"),
    (["p", "p_hat"], r"record: 'p_hat' is not an output of the loop"),
    (["p["], r"record: 'p\[' is not an output of the loop"),
])
def test_record_of_an_unknown_signal_raises(record, pattern):
    sc = _dur(0.02)
    loop = mc.build_loop(sc)
    with pytest.raises(ParameterError, match=pattern):
        run_kernels(plan(loop), mc.initial_state(sc, loop)[:, None], sc.simulation.times, record)
    with pytest.raises(ParameterError, match=pattern):
        simulate_batch([sc], record=tuple(record))


def test_record_keeps_what_was_asked_and_the_metric_inputs():
    r = simulate_batch([_dur(0.02)], record=("y",))
    assert set(r.signals) == {"y", "p", "p_d", "u_sat"}


# --------------------------------------------------------------------------------------------------
# A diverging member
# --------------------------------------------------------------------------------------------------

def test_a_diverging_member_does_not_affect_its_neighbours():
    base = {"simulation.duration": 0.5}
    scs = [Scenario().updated(base),
           Scenario().updated({**base, "controller.law": "tdc", "controller.Gbar": 0.02}),    # diverges
           Scenario().updated({**base, "controller.Gbar": 0.0005}),
           Scenario().updated({**base, "controller.law": "tdc", "controller.Gbar": 0.1}),     # to inf/NaN
           Scenario().updated({**base, "controller.law": "tdc", "controller.Gbar": 0.002})]
    with warnings.catch_warnings():
        warnings.simplefilter("error")        # overflow to inf/NaN is expected, not warned about
        batch = simulate_batch(scs, record=("p", "u_sat", "u"))
    np.testing.assert_array_equal(batch.metrics["diverged"], [False, True, False, True, False])
    # Member 4 (plain TDC, Ḡ = 0.002) touches the wall (peak 1.84 mm) without diverging.
    np.testing.assert_array_equal(batch.metrics["wall_contact"], [False, True, False, True, True])
    assert 0.7 < batch.metrics["peak_abs_error_mm"][4] < 10.0
    assert batch.metrics["peak_abs_error_mm"][1] > 10.0
    assert not np.all(np.isfinite(batch.signals["p"][:, 3]))          # member 3 overflows
    for i in (0, 2, 4):
        alone = simulate_batch([scs[i]], record=("p", "u_sat", "u"))
        for sig in ("p", "u_sat", "u"):
            assert np.all(np.isfinite(batch.signals[sig][:, i]))
            np.testing.assert_allclose(batch.signals[sig][:, i], alone.signals[sig][:, 0], rtol=1e-12, atol=1e-18)
        for key, arr in alone.metrics.items():
            np.testing.assert_allclose(batch.metrics[key][i], arr[0], rtol=1e-12, equal_nan=True, err_msg=key)
    # The diverging member itself is what simulate() gives.
    single = mc.simulate(scs[1], engine="python-control")
    assert single.metrics["diverged"] is True
    np.testing.assert_allclose(batch.signals["p"][:, 1], mc.signal(single.response, "p"), rtol=0, atol=1e-9)


def _ramp_and_delay(outputs):
    # r: the ramp r(t) = t/L, a source every member shares; g: a unit delay of it. Outputs r.y, g.y.
    ramp = io_block(Kernel(inputs=(), outputs=("y[0]",), output=lambda t, x, u, p: np.full((1, 1), t / L)),
                    name="r", dt=None)
    g = io_block(_delay_kernel(), name="g", dt=L)
    return control.interconnect([ramp, g], connections=[["g.x", "r.y"]], inplist=[], outlist=["r.y", "g.y"],
                                outputs=outputs)


def test_a_state_that_is_its_input_is_not_a_view_of_the_signals():
    # g is a unit delay of the ramp r(t) = t/L; its next state is its input itself (a view of the
    # runner's signal array). The ramp, computed first, overwrites that row before g's output reads
    # its state: g.y must still be the ramp one period late, as python-control has it.
    loop = _ramp_and_delay(["ry[0]", "gy[0]"])
    assert [b.name for b in plan(loop).blocks] == ["r", "g"]
    t = np.arange(6) * L
    out = run_kernels(plan(loop), np.array([[-1.0, -2.0]]), t)
    resp = control.input_output_response(loop, t, 0, [-1.0])
    np.testing.assert_array_equal(resp.outputs[1], [-1.0, 0.0, 1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(out["gy"][0], [[-1.0, 0.0, 1.0, 2.0, 3.0, 4.0], [-2.0, 0.0, 1.0, 2.0, 3.0, 4.0]])


def test_a_kernels_prepare_batch_makes_the_batchs_parameters():
    # The runner hands every member's values to prepare_batch when they are not all equal, and
    # prepares once (without it) when they are.
    calls = []

    def batch(members):
        calls.append([m["g.k"] for m in members])
        return np.array([m["g.k"] for m in members])

    k = Kernel(inputs=(), outputs=("y[0]",), params={"g.k": 1.0}, prepare=lambda v: v["g.k"],
               prepare_batch=batch, output=lambda t, x, u, p: np.broadcast_to(p, (1, np.size(p))) * t)
    loop = control.interconnect([io_block(k, name="g", dt=None)], inplist=[], outlist=["g.y"], outputs=["y[0]"])
    t = np.arange(3) * L
    out = run_kernels(plan(loop), np.zeros((0, 3)), t, params=[{"g.k": 1.0}, {"g.k": 2.0}, {"g.k": 4.0}])
    assert calls == [[1.0, 2.0, 4.0]]
    np.testing.assert_array_equal(out["y"][0], np.outer([1.0, 2.0, 4.0], t))
    run_kernels(plan(loop), np.zeros((0, 2)), t, params=[{"g.k": 3.0}, {"g.k": 3.0}])
    assert calls == [[1.0, 2.0, 4.0]]
    run_kernels(plan(loop), np.zeros((0, 2)), t, params=[{"g.k": 3.0}, {"g.k": 5.0}])   # two that differ
    assert calls == [[1.0, 2.0, 4.0], [3.0, 5.0]]


def test_a_signal_of_a_shared_source_and_a_member_row_is_recorded_row_by_row():
    # z[0] is a source every member shares (kept once), z[1] a unit delay of it whose initial state
    # differs per member; both come back (2, B, n_t) in time-last order.
    loop = _ramp_and_delay(["z[0]", "z[1]"])
    t = np.arange(5) * L
    z = run_kernels(plan(loop), np.array([[-1.0, -2.0, -3.0]]), t)["z"]
    assert z.shape == (2, 3, 5)
    np.testing.assert_array_equal(z[0], np.broadcast_to(np.arange(5.0), (3, 5)))
    np.testing.assert_array_equal(z[1], [[s, 0, 1, 2, 3] for s in (-1.0, -2.0, -3.0)])


# --- the runner's own plumbing: what mutation testing asked of it ------------------------------------

@pytest.mark.parametrize("idx, want", [([2, 3, 4], slice(2, 5)), ([4], slice(4, 5)), ([0, 1], slice(0, 2))])
def test_consecutive_rows_are_read_as_a_slice(idx, want):
    from mrcontrol.records import _as_slice
    assert _as_slice(idx) == want


@pytest.mark.parametrize("idx", [[2, 4], [3, 2], [1, 1]])
def test_other_rows_are_read_through_their_indices(idx):
    from mrcontrol.records import _as_slice
    got = _as_slice(idx)
    assert isinstance(got, np.ndarray) and got.tolist() == idx


def _source(name, fn):
    return io_block(Kernel(inputs=(), outputs=("y[0]",), output=fn), name=name, dt=None)


@pytest.mark.parametrize("returns", ["column", "list", "ints", "first-member view"])
def test_a_next_state_of_another_form_is_read_as_the_members_states(returns):
    # the update may return (n, 1) for members that agree, a list, ints, or a view of its input (here
    # member 0's column of it): each is the members' next state, and never a view of the signals
    forms = {"column": lambda t, x, u, p: np.full((1, 1), 7.0), "list": lambda t, x, u, p: [[7.0, 7.0]],
             "ints": lambda t, x, u, p: np.full((1, 2), 7), "first-member view": lambda t, x, u, p: u[:, :1]}
    k = Kernel(inputs=("x[0]",), outputs=("y[0]",), states=("s[0]",), output=lambda t, x, u, p: x,
               update=forms[returns], direct=())
    ramp = _source("r", lambda t, x, u, p: np.full((1, 1), t / L))
    h = io_block(_delay_kernel(), name="h", dt=L)                 # a state before g's in the state vector
    loop = control.interconnect([ramp, h, io_block(k, name="g", dt=L)], connections=[["g.x", "r.y"], ["h.x", "r.y"]],
                                inplist=[], outlist=["g.y", "h.y"], outputs=["gy[0]", "hy[0]"])
    t = np.arange(5) * L
    out = run_kernels(plan(loop), np.array([[0.0, 0.0], [-1.0, -2.0]]), t)
    gy = out["gy"][0]
    np.testing.assert_array_equal(out["hy"][0], [[0.0, 0.0, 1.0, 2.0, 3.0]] * 2)
    later = [0.0, 1.0, 2.0, 3.0] if returns == "first-member view" else [7.0] * 4
    np.testing.assert_array_equal(gy, [[-1.0] + later, [-2.0] + later])


@pytest.mark.filterwarnings("ignore:Unused output")
def test_loop_response_is_input_output_response_with_its_states_and_params():
    # the delay g's state is neither read nor recorded as an output of interest, and still steps
    k = Kernel(inputs=(), outputs=("y[0]",), params={"r.k": 1.0},
               output=lambda t, x, u, p: p["r.k"] * np.full((1, 1), t))
    g = io_block(_delay_kernel(), name="g", dt=L)
    loop = control.interconnect([io_block(k, name="r", dt=None), g], connections=[["g.x", "r.y"]], inplist=[],
                                outlist=["r.y"], outputs=["ry[0]"])
    t = np.arange(6) * L
    for params in (None, {"r.k": 3.0}):
        got = mc.loop_response(loop, t, [0.5], params=params)
        want = control.input_output_response(loop, t, 0, [0.5], params=params)
        np.testing.assert_array_equal(got.outputs, want.outputs)
        np.testing.assert_array_equal(got.states, want.states)
        assert got.params == want.params
    assert got.states[0, 2] == 3.0 * t[1]
    with pytest.raises(ParameterError, match=r"^initial_state of shape \(2,\): must be \(1,\), the loop's states$"):
        mc.loop_response(loop, t, [0.5, 1.0])


@pytest.mark.filterwarnings("ignore:Unused output")
def test_a_probed_input_and_its_sources_run_although_no_output_is_recorded():
    # the loop's outputs are two blocks' inputs (probes): s.x (from the ramp r) and h.x (from the constant
    # q); s and h are static and nobody reads them. The blocks' names sort otherwise than their inputs.
    s = io_block(_gain_kernel(2.0), name="s", dt=None)
    h = io_block(_gain_kernel(3.0), name="a", dt=None)
    loop = control.interconnect([s, h, _source("r", lambda t, x, u, p: np.full((1, 1), t / L)),
                                 _source("q", lambda t, x, u, p: np.full((1, 1), 5.0))],
                                connections=[["s.x", "r.y"], ["a.x", "q.y"]], inplist=[], outlist=["s.x", "a.x"],
                                outputs=["sx[0]", "ax[0]"])
    t = np.arange(4) * L
    out = run_kernels(plan(loop), np.zeros((0, 2)), t)
    np.testing.assert_array_equal(out["sx"][0], [np.arange(4.0)] * 2)
    np.testing.assert_array_equal(out["ax"][0], [[5.0] * 4] * 2)
    # only the second block's input probed: its source runs, the first block and its source need not
    one = control.interconnect([s, h, _source("r", lambda t, x, u, p: np.full((1, 1), t / L)),
                                _source("q", lambda t, x, u, p: np.full((1, 1), 5.0))],
                               connections=[["s.x", "r.y"], ["a.x", "q.y"]], inplist=[], outlist=["a.x"],
                               outputs=["ax[0]"])
    np.testing.assert_array_equal(run_kernels(plan(one), np.zeros((0, 2)), t)["ax"][0], [[5.0] * 4] * 2)


@pytest.mark.filterwarnings("ignore:Unused output")
def test_a_block_without_outputs_steps_its_state():
    # a sink accumulates m.y = q.y - r.y; it has a state and no outputs and sits last. m reads q, then r,
    # with an unread source d listed between them, so the runner moves r's row next to q's.
    sink = io_block(Kernel(inputs=("x[0]",), outputs=(), states=("s[0]",), output=lambda t, x, u, p: x[:0],
                           update=lambda t, x, u, p: x + u, direct=()), name="sink", dt=L)
    m = io_block(Kernel(inputs=("a[0]", "b[0]"), outputs=("y[0]",), output=lambda t, x, u, p: u[:1] - u[1:]),
                 name="m", dt=None)
    q, ramp = (_source("q", lambda t, x, u, p: np.full((1, 1), 1.0)),
               _source("r", lambda t, x, u, p: np.full((1, 1), t / L)))
    unread = _source("d", lambda t, x, u, p: np.full((1, 1), 9.0))
    loop = control.interconnect([q, unread, ramp, m, sink],
                                connections=[["m.a", "q.y"], ["m.b", "r.y"], ["sink.x", "m.y"]],
                                inplist=[], outlist=["q.y"], outputs=["qy[0]"])
    from mrcontrol import engine
    assert [r.out.start for r in engine._laid_out(plan(loop)).blocks] != [r.out.start for r in plan(loop).blocks]
    t = np.arange(5) * L
    got = mc.loop_response(loop, t, [0.0])
    np.testing.assert_array_equal(got.states[0], [0.0, 1.0, 1.0, 0.0, -2.0])
    np.testing.assert_array_equal(got.states, control.input_output_response(loop, t, 0, [0.0]).states)


def test_shared_signals_before_a_mixed_one_are_taken_row_by_row():
    # a: a constant every member shares; z: the ramp (shared) and its delay (per member), taken after a
    q = _source("q", lambda t, x, u, p: np.full((1, 1), 5.0))
    ramp = _source("r", lambda t, x, u, p: np.full((1, 1), t / L))
    loop = control.interconnect([q, ramp, io_block(_delay_kernel(), name="g", dt=L)],
                                connections=[["g.x", "r.y"]], inplist=[], outlist=["q.y", "r.y", "g.y"],
                                outputs=["a[0]", "z[0]", "z[1]"])
    t = np.arange(4) * L
    out = run_kernels(plan(loop), np.array([[-1.0, -2.0]]), t)
    assert out["a"].shape == (1, 2, 4) and out["z"].shape == (2, 2, 4)
    np.testing.assert_array_equal(out["a"][0], [[5.0] * 4] * 2)
    np.testing.assert_array_equal(out["z"][0], [np.arange(4.0)] * 2)
    np.testing.assert_array_equal(out["z"][1], [[-1.0, 0.0, 1.0, 2.0], [-2.0, 0.0, 1.0, 2.0]])


def test_an_output_without_feedthrough_is_given_inputs_of_the_right_shape():
    # its output reads only the shape of its inputs, as it may
    k = Kernel(inputs=("x[0]",), outputs=("y[0]",), states=("s[0]",), direct=(),
               output=lambda t, x, u, p: x + 0.0 * u[:1], update=lambda t, x, u, p: x + 1.0)
    loop = control.interconnect([_source("r", lambda t, x, u, p: np.full((1, 1), 1.0)), io_block(k, name="g", dt=L)],
                                connections=[["g.x", "r.y"]], inplist=[], outlist=["g.y"], outputs=["gy[0]"])
    out = run_kernels(plan(loop), np.array([[0.0, 10.0]]), np.arange(3) * L)
    np.testing.assert_array_equal(out["gy"][0], [[0.0, 1.0, 2.0], [10.0, 11.0, 12.0]])
