"""The batched ``input_output_response`` of any closed diagram (``mrcontrol.batch_response``) and the
:class:`~mrcontrol.batch.BatchResult` it and ``simulate_batch`` return: text and HTML reprs, records,
pandas.

Each member of ``batch_response`` is checked against ``control.input_output_response`` of the same loop
with that member's ``params`` and initial state.
"""

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.blocks.kernel import Kernel, io_block
from mrcontrol.errors import ParameterError

DT = 0.05
T = np.arange(80) * DT


def _oscillator():
    """A damped oscillator driven by ``w``, its damping and frequency parameters (discrete, no feedthrough)."""
    def step(x, w, p):
        r, th = p["osc.r"], p["osc.theta"]
        c, s = r * np.cos(th), r * np.sin(th)
        return np.concatenate([c * x[0:1] - s * x[1:2] + w, s * x[0:1] + c * x[1:2]])

    k = Kernel(inputs=("w[0]",), outputs=("y[0]",), states=("x0", "x1"), direct=(),
               output=lambda t, x, u, p: x[0:1] + 0.5 * x[1:2], update=lambda t, x, u, p: step(x, u, p),
               params={"osc.r": 0.95, "osc.theta": 0.3})
    return io_block(k, name="osc", dt=DT)


def _feedback():
    """Static ``w = -k tanh(y) + b``: a nonlinear feedback with two parameters."""
    k = Kernel(inputs=("y[0]",), outputs=("w[0]",), output=lambda t, x, u, p: -p["fb.k"] * np.tanh(u) + p["fb.b"],
               params={"fb.k": 0.4, "fb.b": 0.1})
    return io_block(k, name="fb", dt=None)


def _loop():
    return control.interconnect([_oscillator(), _feedback()], connections=[["osc.w", "fb.w"], ["fb.y", "osc.y"]],
                                inplist=[], outlist=["osc.y", "fb.w"], outputs=["y", "w"], name="ring")


MEMBERS = [{}, {"osc.r": 0.8}, {"fb.k": 1.5, "osc.theta": 0.7}, {"fb.b": -0.3, "osc.r": 0.99}]
X0 = np.array([[0.0, 1.0, -0.5, 0.2], [0.0, 0.0, 0.3, -0.1]])


@pytest.mark.parametrize("form", ["list", "dict"])
def test_each_member_equals_input_output_response(form):
    loop = _loop()
    if form == "list":
        params = MEMBERS
    else:                                             # the same members as a dict of per-member lists
        keys = sorted({k for m in MEMBERS for k in m})
        params = {k: [m.get(k, loop.params[k]) for m in MEMBERS] for k in keys}
    res = mr.batch_response(loop, T, X0, params=params)
    assert res.signals["y"].shape == (1, 4, len(T))
    for i, m in enumerate(MEMBERS):
        ref = control.input_output_response(loop, T, 0, X0[:, i], params=m)
        np.testing.assert_allclose(res.signals["y"][0, i], ref.outputs[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.signals["w"][0, i], ref.outputs[1], rtol=0, atol=1e-12)
    assert len({tuple(np.round(res.signals["y"][0, i, -5:], 9)) for i in range(4)}) == 4   # all differ


def test_one_initial_state_and_a_shared_value_serve_every_member():
    loop = _loop()
    res = mr.batch_response(loop, T, [0.2, 0.0], params={"fb.k": [0.1, 0.2, 0.3], "osc.r": 0.9})
    for i, k in enumerate([0.1, 0.2, 0.3]):
        ref = control.input_output_response(loop, T, 0, [0.2, 0.0], params={"fb.k": k, "osc.r": 0.9})
        np.testing.assert_allclose(res.signals["y"][0, i], ref.outputs[0], rtol=0, atol=1e-12)


def test_the_loops_own_params_are_the_defaults():
    # params given to interconnect win over the blocks' own, as python-control resolves them.
    blocks = [_oscillator(), _feedback()]
    loop = control.interconnect(blocks, connections=[["osc.w", "fb.w"], ["fb.y", "osc.y"]], inplist=[],
                                outlist=["osc.y"], outputs=["y"], params={"fb.b": 0.5, "osc.r": 0.9,
                                                                          "osc.theta": 0.3, "fb.k": 0.4})
    res = mr.batch_response(loop, T, [0.0, 0.0])
    ref = control.input_output_response(loop, T, 0, [0.0, 0.0])
    np.testing.assert_allclose(res.signals["y"][0, 0], ref.outputs[0], rtol=0, atol=1e-12)
    other = control.input_output_response(_loop(), T, 0, [0.0, 0.0])
    assert np.max(np.abs(ref.outputs[0] - other.outputs[0])) > 0.1


@pytest.mark.parametrize("kwargs, pattern", [
    (dict(initial_state=np.zeros(3)), r"initial_state of shape \(3,\): must be \(2,\) or \(2, B\)"),
    (dict(initial_state=np.zeros((2, 3)), params=[{}, {}]), r"params: 2 members, but the initial states have 3"),
    (dict(params={"fb.k": [1.0, 2.0], "fb.b": [0.1, 0.2, 0.3]}), r"per-member lists of different lengths, \[2, 3\]"),
    (dict(params=[{}, 3]), r"params\[1\] = 3: must be a dict of parameter values"),
    (dict(params="fb.k=1"), r"params = 'fb.k=1': must be a dict or a list of dicts"),
    (dict(params=[]), r"params: 0 members"),
    (dict(timepts=np.arange(5) * 0.04), r"timepts: must be spaced by the loop's period dt = 0\.05 s"),
    (dict(timepts=np.zeros((2, 2))), r"timepts: must be a non-empty 1-D array"),
    (dict(record="y"), r"record = 'y': must be a list of signal names"),
    (dict(record=["q"]), r"record: 'q' is not an output of the loop"),
])
def test_bad_arguments_are_refused(kwargs, pattern):
    args = dict(loop=_loop(), timepts=T, initial_state=[0.0, 0.0])
    args.update(kwargs)
    with pytest.raises(ParameterError, match=pattern):
        mr.batch_response(**args)


def test_a_continuous_time_loop_is_refused_naming_the_fix():
    sc = mr.Scenario()
    plant = mr.continuous_plant(sc.bead, sc.blood, sc.up, 1)
    loop = control.interconnect([plant], inplist=[], outlist=["plant.p"], outputs=["p"], check_unused=False)
    with pytest.raises(ParameterError, match=r"loop\.dt = 0: the batched runner steps discrete-time loops"):
        mr.batch_response(loop, T, [0.0, 0.0])


def test_simulate_batch_result_repr_records_and_pandas():
    pd = pytest.importorskip("pandas")
    base = mr.Scenario().updated({"simulation.duration": 0.5})
    res = mr.simulate_batch([base.updated({"controller.Gbar": g}) for g in (0.0006, 0.001, 0.002)])
    assert res.n_members == 3
    assert res.varying() == {"controller.Gbar": [0.0006, 0.001, 0.002]}
    text = repr(res)
    assert text.startswith("<BatchResult 3 members × 251 samples (0–0.5 s); signals ")
    assert text.endswith(f"{len(mr.METRIC_KEYS)} metrics; varying: controller.Gbar>")
    rec = res.to_records()
    assert [r["controller.Gbar"] for r in rec] == [0.0006, 0.001, 0.002]
    assert rec[1]["transient_peak_mm"] == pytest.approx(float(res.metrics["transient_peak_mm"][1]), rel=0)
    df = res.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df.columns) == ["controller.Gbar", *res.metrics]
    assert df.shape == (3, 1 + len(res.metrics))
    assert "<table" in res._repr_html_()


def test_batch_response_result_has_no_metrics_and_says_so():
    res = mr.batch_response(_loop(), T, [0.0, 0.0], params={"fb.k": [0.1, 0.2]})
    assert res.metrics == {} and res.scenarios is None
    assert repr(res) == ("<BatchResult 2 members × 80 samples (0–3.95 s); signals w, y; 0 metrics; "
                         "varying: fb.k>")
    w, y = res.signals["w"], res.signals["y"]
    rec = res.to_records()
    assert [r["fb.k"] for r in rec] == [0.1, 0.2]
    assert list(rec[0]) == ["fb.k", "w[0] final", "w[0] peak |.|", "y[0] final", "y[0] peak |.|"]
    for m in range(2):                       # the summary, by hand from the signals
        assert rec[m]["y[0] final"] == y[0, m, -1]
        assert rec[m]["y[0] peak |.|"] == max(abs(v) for v in y[0, m])
        assert rec[m]["w[0] peak |.|"] == max(abs(v) for v in w[0, m])


def test_batch_response_to_pandas_holds_the_summary_and_the_signals():
    pytest.importorskip("pandas")
    res = mr.batch_response(_loop(), T, [0.0, 0.0], params={"fb.k": [0.1, 0.2]})
    df = res.to_pandas()
    assert df.shape == (2, 5) and df["y[0] final"].tolist() == res.signals["y"][0, :, -1].tolist()
    long = res.to_pandas(signals=True)
    assert list(long.columns) == ["member", "time", "w[0]", "y[0]"] and long.shape == (2 * len(T), 4)
    second = long[long["member"] == 1]
    assert second["time"].tolist() == res.time.tolist()
    assert second["y[0]"].tolist() == res.signals["y"][0, 1].tolist()


def test_to_pandas_without_pandas_names_the_extra(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("no pandas here")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    res = mr.batch_response(_loop(), T[:3], [0.0, 0.0])
    with pytest.raises(ImportError, match=r"pip install 'mrcontrol\[tables\]'"):
        res.to_pandas()
    assert res._repr_html_() is None


def test_members_of_the_structure_check_and_its_messages():
    from mrcontrol.batch import _check_batch
    with pytest.raises(ParameterError, match=r"^scenarios = \[\]: need at least one scenario$"):
        _check_batch([])
    a = mr.Scenario()
    with pytest.raises(ParameterError, match=r"^scenarios\[1\]: differs from scenarios\[0\] in structure \(axes, "
                       r"sample time, duration, sub-steps, trajectory, flow function, acceleration estimate, "
                       r"actuator limit mode, filter placement or vessel axis\); batch only members that differ "
                       r"in parameter values$"):
        _check_batch([a, a.updated({"simulation.substeps": 4})])


@pytest.mark.parametrize("params, pattern", [
    ({"fb.k": [1.0, 2.0], "fb.b": [0.1, 0.2, 0.3]},
     r"^params: per-member lists of different lengths, \[2, 3\] \(with the initial states' columns\); give one "
     r"value per member, or a single value$"),
    ([{}, {"fb.kk": 1.0}], r"^params\[1\]: unknown parameter 'fb\.kk' \(did you mean 'fb\.k' or 'fb\.b'\?\); the "
                           r"loop's parameters are in loop\.params$"),
    ({"zzzz": 1.0}, r"^params: unknown parameter 'zzzz'; the loop's parameters are in loop\.params$"),
    ({"osc.rr": 1.0}, r"^params: unknown parameter 'osc\.rr' \(did you mean 'osc\.r'\?\); the loop's"),
])
def test_parameter_errors_in_full(params, pattern):
    with pytest.raises(ParameterError, match=pattern):
        mr.batch_response(_loop(), T, [0.0, 0.0], params=params)


def test_suggestions_are_the_two_closest_names():
    from mrcontrol.batch import check_params
    with pytest.raises(ParameterError, match=r"\(did you mean 'a\.bcd' or 'a\.bcxyz'\?\); the loop's"):
        check_params(["qqqq", "a.bcxyzw", "a.bcxyz", "a.bcd"], {"a.bc": 1})


@pytest.mark.parametrize("timepts, n_t", [([0.0], 1), (np.arange(3) * DT, 3), ([0, 1], None)])
def test_time_points(timepts, n_t):
    loop = _loop()
    if n_t is None:                           # integers are times too: 0 and 1 s are not 0.05 s apart
        with pytest.raises(ParameterError, match=r"timepts: must be spaced by the loop's period dt = 0\.05 s"):
            mr.batch_response(loop, timepts, [0.0, 0.0])
        return
    res = mr.batch_response(loop, timepts, [0.0, 0.0])
    assert res.signals["y"].shape == (1, 1, n_t) and res.time.dtype == float


def test_times_within_rounding_of_the_period_are_accepted_and_others_not():
    loop = _loop()
    ok = np.arange(4) * DT * (1 + 1e-12)
    assert mr.batch_response(loop, ok, [0.0, 0.0]).signals["y"].shape == (1, 1, 4)
    with pytest.raises(ParameterError, match="spaced"):
        mr.batch_response(loop, np.arange(4) * DT * (1 + 1e-6), [0.0, 0.0])
    with pytest.raises(ParameterError, match="spaced"):
        mr.batch_response(loop, np.array([0.0, DT, 2 * DT, 3.5 * DT]), [0.0, 0.0])


@pytest.mark.parametrize("timepts", [[0.0, np.nan], [0.0, np.inf], []])
def test_time_points_must_be_finite_and_not_empty(timepts):
    with pytest.raises(ParameterError, match=r"^timepts: must be a non-empty 1-D array of finite times"):
        mr.batch_response(_loop(), timepts, [0.0, 0.0])


def test_a_loop_of_unspecified_time_base_is_refused():
    k = Kernel(inputs=(), outputs=("y[0]",), states=("s",), output=lambda t, x, u, p: x,
               update=lambda t, x, u, p: x, direct=())
    loop = control.interconnect([io_block(k, name="s", dt=True)], inplist=[], outlist=["s.y"], outputs=["y"])
    with pytest.raises(ParameterError, match=r"^loop\.dt = True: the batched runner steps discrete-time loops \(dt "
                       r"= the controller period\); give the blocks their period \(dt=True leaves it unspecified\)$"):
        mr.batch_response(loop, [0.0, 1.0], [0.0])


def test_integer_initial_states_are_floats():
    res = mr.batch_response(_loop(), T, [1, 0])
    ref = mr.batch_response(_loop(), T, [1.0, 0.0])
    np.testing.assert_array_equal(res.signals["y"], ref.signals["y"])
    assert res.signals["y"][0, 0, 0] == 1.0


def test_one_member_by_default_and_two_columns_give_two():
    assert mr.batch_response(_loop(), T, [0.0, 0.0]).n_members == 1
    assert mr.batch_response(_loop(), T, np.zeros((2, 2))).n_members == 2
    assert mr.batch_response(_loop(), T, [0.0, 0.0], params={"fb.k": 0.3}).n_members == 1


def test_unhashable_values_are_prepared_per_member():
    # A list value cannot key the memo: each member is prepared on its own, and still right.
    calls = []

    def prepare(values):
        calls.append(values["g.k"])
        return float(np.sum(values["g.k"]))

    k = Kernel(inputs=("u[0]",), outputs=("y[0]",), params={"g.k": [1.0]}, prepare=prepare,
               output=lambda t, x, u, p: p * u)
    d = Kernel(inputs=("u[0]",), outputs=("y[0]",), states=("s[0]",), output=lambda t, x, u, p: x,
               update=lambda t, x, u, p: u + 1.0, direct=())
    loop = control.interconnect([io_block(k, name="g", dt=None), io_block(d, name="d", dt=DT)],
                                connections=[["g.u", "d.y"], ["d.u", "g.y"]], inplist=[], outlist=["d.y"],
                                outputs=["s"])
    del calls[:]
    res = mr.batch_response(loop, T[:6], [0.0], params=[{"g.k": [0.25, 0.25]}, {"g.k": [0.5]}, {"g.k": [0.5]}])
    assert len(calls) == 3
    k_ = np.array([0.5, 0.5, 0.5])[:, None]
    n = np.arange(6)[None, :]
    np.testing.assert_allclose(res.signals["s"][0], (1 - k_ ** n) / (1 - k_), rtol=1e-14)


def test_records_of_array_metrics_are_lists():
    from mrcontrol.batch import _scalar
    assert _scalar(np.float64(2.5)) == 2.5 and type(_scalar(np.float64(2.5))) is float
    assert _scalar(np.array([1.0, 2.0])) == [1.0, 2.0]
    assert _scalar(np.array(True)) is True


def test_a_per_member_list_must_match_the_initial_states_columns():
    with pytest.raises(ParameterError, match=r"^params: per-member lists of different lengths, \[2, 3\]"):
        mr.batch_response(_loop(), T, np.zeros((2, 3)), params={"fb.k": [1.0, 2.0]})


def test_run_kernels_refuses_a_member_count_that_is_not_the_states():
    from mrcontrol.batch import plan, run_kernels
    with pytest.raises(ParameterError, match=r"^params: 1 members, but x0 has 2 columns$"):
        run_kernels(plan(_loop()), np.zeros((2, 2)), T, params=[{}])


def test_members_that_differ_in_what_cannot_be_batched_name_the_block():
    k = Kernel(inputs=("u[0]",), outputs=("y[0]",), params={"g.mode": "a"}, prepare=lambda v: v["g.mode"],
               output=lambda t, x, u, p: u)
    d = Kernel(inputs=("u[0]",), outputs=("y[0]",), states=("s[0]",), output=lambda t, x, u, p: x,
               update=lambda t, x, u, p: u, direct=())
    loop = control.interconnect([io_block(k, name="g", dt=None), io_block(d, name="d", dt=DT)],
                                connections=[["g.u", "d.y"], ["d.u", "g.y"]], inplist=[], outlist=["d.y"],
                                outputs=["s"])
    with pytest.raises(ParameterError, match=r"^parameters of block 'g': members differ in a value of type str"):
        mr.batch_response(loop, T, [0.0], params={"g.mode": ["a", "b"]})


def test_a_blocks_own_params_changed_after_it_was_made_are_honoured_by_both_engines():
    osc = _oscillator()
    osc.params["osc.r"] = 0.5                       # python-control reads the system's params, not the kernel's
    loop = control.interconnect([osc, _feedback()], connections=[["osc.w", "fb.w"], ["fb.y", "osc.y"]],
                                inplist=[], outlist=["osc.y"], outputs=["y"], params={})
    ref = control.input_output_response(loop, T, 0, [1.0, 0.0])
    res = mr.batch_response(loop, T, [1.0, 0.0])
    np.testing.assert_allclose(res.signals["y"][0, 0], ref.outputs[0], rtol=0, atol=1e-12)
    plain = control.input_output_response(_loop(), T, 0, [1.0, 0.0])
    assert np.max(np.abs(ref.outputs[0] - plain.outputs[0])) > 0.1


def test_times_a_little_off_the_period_beyond_rounding_are_refused():
    with pytest.raises(ParameterError, match="spaced"):
        mr.batch_response(_loop(), np.arange(4) * DT * (1 + 1e-7), [0.0, 0.0])


def test_integer_time_points_are_times():
    k = Kernel(inputs=(), outputs=("y[0]",), states=("s",), output=lambda t, x, u, p: x,
               update=lambda t, x, u, p: x + t, direct=())
    loop = control.interconnect([io_block(k, name="c", dt=1)], inplist=[], outlist=["c.y"], outputs=["y"])
    res = mr.batch_response(loop, [0, 1, 2, 3], [0.0])
    assert res.time.dtype == float and res.signals["y"][0, 0].tolist() == [0.0, 0.0, 1.0, 3.0]


def test_repr_names_every_varying_parameter_or_none():
    many = mr.batch_response(_loop(), T[:3], [0.0, 0.0], params={"fb.k": [0.1, 0.2], "fb.b": [0.0, 0.1]})
    assert repr(many).endswith("varying: fb.k, fb.b>")
    assert repr(mr.batch_response(_loop(), T[:3], [0.0, 0.0])).endswith("0 metrics; varying: none>")
