"""A fuzzer over the Python API: hypothesis draws the arguments of the public functions.

Each call must end in one of two ways: a result of the promised kind (the right type and shapes, finite
numbers where they must be), or a :class:`mrcontrol.MrcontrolError` subclass. Any other exception
(``IndexError``, ``TypeError``, ``OverflowError``, ``ZeroDivisionError``, ``StopIteration``,
``AttributeError``, a numpy broadcasting error, ``MemoryError`` past the memory cap, ``TimeoutError``
past the time limit) fails the test, and hypothesis shrinks it to a minimal call.

The arguments mix plausible values with hostile ones: NaN, ±inf, 1e300, -0.0, 5e-324, huge integers,
strings, bytes, None, booleans, empty and ragged lists, wrong-shaped arrays, objects of the wrong kind.
Runs are short (a few controller periods). Every test is derandomised and database-less, so CI replays
the same examples; the whole file runs in well under a minute on one core.
"""

import contextlib
import copy
import datetime
import math
import os
import resource
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from test_fuzz_scenario import time_limit

import mrcontrol as mc
from mrcontrol import MrcontrolError

# report_multiple_bugs=False: while a defect is open, hypothesis shrinks one failure per test, not every
# distinct one (minutes for compute_metrics), so that a failing run stays within CI's time.
FUZZ = settings(derandomize=True, deadline=None, database=None, max_examples=60, report_multiple_bugs=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])
REFUSED = object()
#: Per-call limits: a call past them is a hang or a blow-up, reported as TimeoutError or MemoryError.
SECONDS, EXTRA_BYTES = 20, 1_500_000_000


@contextlib.contextmanager
def bounded():
    """At most :data:`SECONDS` of wall time and :data:`EXTRA_BYTES` more address space than now."""
    old_limit = resource.getrlimit(resource.RLIMIT_AS)
    if os.path.exists("/proc/self/statm"):            # Linux: cap the address space (elsewhere, time only)
        with open("/proc/self/statm") as f:
            in_use = int(f.read().split()[0]) * resource.getpagesize()
        cap = in_use + EXTRA_BYTES
        if old_limit[1] != resource.RLIM_INFINITY:
            cap = min(cap, old_limit[1])
        resource.setrlimit(resource.RLIMIT_AS, (cap, old_limit[1]))
    try:
        with time_limit(SECONDS):
            yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, old_limit)


@contextlib.contextmanager
def quiet_stdin():
    """Standard input from /dev/null during the call, and fds 0-2 restored after it (a call that opens
    and closes a file descriptor must not close the test process's own)."""
    saved = [os.dup(fd) for fd in (0, 1, 2)]
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    stdin = sys.stdin
    try:
        yield
    finally:
        sys.stdin = stdin
        for fd, copy_ in zip((0, 1, 2), saved):
            os.dup2(copy_, fd)
            os.close(copy_)


def outcome(f, *args, **kwargs):
    """``f(*args, **kwargs)`` within :func:`bounded`, or :data:`REFUSED` for a MrcontrolError.

    Any other exception propagates: that is the failure the fuzzer looks for.
    """
    with bounded(), np.errstate(all="ignore"):
        try:
            return f(*args, **kwargs)
        except MrcontrolError as exc:
            assert str(exc).strip() and "\n" not in str(exc).strip(), f"a refusal of more than one line: {exc!r}"
            return REFUSED


def finite(x):
    return bool(np.all(np.isfinite(np.asarray(x, dtype=float))))


# ---------------------------------------------------------------------------------------------- values
SPECIAL_FLOATS = [0.0, -0.0, 1.0, -1.0, 1e300, -1e300, 1e-300, 5e-324, 1.7976931348623157e308, math.nan,
                  math.inf, -math.inf, 2.0**53 + 1, 1e-12, 0.5]
magnitudes = st.builds(lambda m, e: m * 10.0**e, st.floats(-10, 10), st.integers(-12, 12))
floats_any = st.one_of(st.sampled_from(SPECIAL_FLOATS), magnitudes, st.floats(allow_nan=True, allow_infinity=True))
ints_any = st.one_of(st.integers(-3, 12), st.sampled_from([2**31, 2**63, -(2**63) - 1, 10**30, 10**400]))
scalars = st.one_of(floats_any, ints_any, st.booleans(), st.none(), st.text(max_size=6),
                    st.sampled_from(["", "x", "none", "kalman", "uniform", "norm", "nan", "-inf", "1e300"]),
                    st.binary(max_size=4), st.sampled_from([1j, object(), (), [], {}, np.float32(1e38)]))
anything = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                        max_leaves=6)
#: Values a TOML file can hold: no None, no bytes; dates and times; nested tables and arrays.
toml_scalars = st.one_of(floats_any, st.integers(-(2**63), 2**63 - 1), st.booleans(), st.text(max_size=6),
                         st.dates(), st.times(), st.datetimes(timezones=st.just(datetime.timezone.utc)))
toml_values = st.recursive(toml_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["to", "duration", "a", "mean"]), inner, max_size=3)),
    max_leaves=8)
arrays_any = st.one_of(
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4), elements=floats_any),
    hnp.arrays(np.int64, hnp.array_shapes(min_dims=1, max_dims=2, max_side=3)),
    st.lists(floats_any, max_size=4), st.lists(st.lists(floats_any, max_size=3), max_size=3),
)
#: Numbers and rectangular arrays of numbers of any value and shape: what the block functions take
#: (array_like; a ragged list is not one).
numeric_any = st.one_of(floats_any, arrays_any.filter(lambda a: not isinstance(a, list) or
                                                      not any(isinstance(x, list) for x in a)))


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


DEFAULTS = mc.Scenario().to_dict()
OPTIONAL = {"actuator.u_max": 0.07, "filter.measurement_variance": 3e-9, "filter.input_gain": 800.0,
            "filter.initial_covariance": [3e-9, 1e-4, 1e2], "vessel.direction": [1.0], "vessel.point": [0.0]}
KEYS = sorted(set(_flat(DEFAULTS)) | set(OPTIONAL))
DEFAULT_VALUES = {**OPTIONAL, **_flat(DEFAULTS)}
JUNK_KEYS = ["controller.Gbr", "nosuch.x", "simulation", "", ".", "controller..Gbar", "controller.Gbar.x",
             "simulation.axis", "trajectory.segments.0"]
dotted_keys = st.one_of(st.sampled_from(KEYS), st.sampled_from(KEYS), st.sampled_from(JUNK_KEYS), st.text(max_size=8))


@st.composite
def plausible_values(draw, key, wild=True):
    """A value of the key's default type and shape, of any size; or (if ``wild``) anything at all."""
    default = DEFAULT_VALUES.get(key)
    if wild and draw(st.integers(0, 3)) == 0:
        return draw(anything)
    if isinstance(default, bool):
        return draw(st.booleans())
    if isinstance(default, int):
        return draw(st.one_of(st.integers(-3, 200), ints_any))
    if isinstance(default, float):
        return draw(st.one_of(floats_any, st.builds(lambda e: default * 10.0**e, st.integers(-6, 6))))
    if isinstance(default, str):
        return draw(st.sampled_from(["none", "uniform", "gaussian", "kalman", "observer", "feedback", "command",
                                     "norm", "axis", "tdc", "central", "thesis-1d", "thesis-2d", default, "x"]))
    if isinstance(default, list) and default and isinstance(default[0], dict):
        return draw(st.lists(st.fixed_dictionaries({"to": st.lists(floats_any, max_size=3), "duration": floats_any}),
                             max_size=3))
    if isinstance(default, list):
        return draw(st.lists(floats_any, min_size=len(default), max_size=len(default)))
    return draw(anything)


@st.composite
def changes(draw, max_keys=3, keys=dotted_keys, wild=True):
    out = {}
    for key in draw(st.lists(keys, min_size=1, max_size=max_keys, unique=True)):
        out[key] = draw(plausible_values(key, wild))
    return out


SHORT = mc.Scenario().updated({"simulation.duration": 0.01})
SHORT_KEYS = st.sampled_from([k for k in KEYS if k not in ("simulation.duration", "simulation.sample_time")])


def short_run_scenario(draw_changes):
    """SHORT with the changes, or REFUSED; runs longer than 40 periods x 40 sub-steps are not drawn."""
    sc = outcome(SHORT.updated, draw_changes)
    if sc is not REFUSED:
        assert isinstance(sc, mc.Scenario)
        assume(sc.simulation.n_steps <= 40 and sc.simulation.n_steps * sc.simulation.substeps <= 1600)
    return sc


WINDOWED = ("hold_min_mm", "hold_max_mm", "transient_peak_mm")
#: Calls that ran (not refused): a fuzzer whose every draw is refused would prove nothing about the runs.
RAN = {"simulate": 0, "simulate_batch": 0, "batch_response": 0}


def check_metrics(metrics, where):
    assert set(metrics) == set(mc.METRIC_KEYS), where
    if not np.any(metrics["diverged"]):
        bad = {k: v for k, v in metrics.items() if k not in WINDOWED and not finite(v)}
        assert not bad, f"non-finite metrics {bad} in a run not marked diverged: {where}"


# ----------------------------------------------------------------------------------------- scenarios
@FUZZ
@given(st.one_of(anything, st.sampled_from(["", ".", "/", "/nonexistent/x.toml", b"/nonexistent", "\x00",
                                            "a\x00b.toml", "x" * 5000, os.devnull, 0, 1, 2, -1, 10**6, True, False,
                                            None, 3.5, ["a.toml"], object()])))
def test_load_scenario_on_any_argument(arg):
    with quiet_stdin():
        got = outcome(mc.load_scenario, arg)
    assert got is REFUSED or isinstance(got, mc.Scenario), repr(got)


@st.composite
def scenario_dicts(draw):
    """The defaults with one to three keys replaced or removed, or a random nest of TOML values."""
    if draw(st.integers(0, 4)) == 0:
        return draw(st.dictionaries(st.sampled_from(list(DEFAULTS) + ["x", ""]),
                                    st.one_of(toml_values, st.dictionaries(st.text(max_size=5), toml_values,
                                                                           max_size=3)), max_size=3))
    data = copy.deepcopy(DEFAULTS)
    for key in draw(st.lists(dotted_keys, min_size=1, max_size=3, unique=True)):
        *path, last = key.split(".")
        node = data
        for p in path:
            child = node.get(p) if isinstance(node, dict) else None
            if not isinstance(child, dict):
                child = {}
                if isinstance(node, dict):
                    node[p] = child
            node = child
        if draw(st.integers(0, 5)) == 0:
            node.pop(last, None)
        else:
            node[last] = draw(st.one_of(toml_values, plausible_values(key)))
    return data


@FUZZ
@given(st.one_of(scenario_dicts(), scenario_dicts(), anything))
def test_scenario_from_dict_on_nested_values(data):
    got = outcome(mc.scenario_from_dict, data)
    if got is not REFUSED:
        assert isinstance(got, mc.Scenario)
        again = outcome(mc.scenario_from_dict, got.to_dict())
        assert again == got, f"to_dict does not read back: {data!r}"


@FUZZ
@given(st.one_of(changes(), anything))
def test_scenario_updated_with_any_change(change):
    got = outcome(mc.Scenario().updated, change)
    assert got is REFUSED or isinstance(got, mc.Scenario)


# ------------------------------------------------------------------------------------------ the loop
LOOP_SCENARIOS = [SHORT] + [SHORT.updated(c) for c in (
    {"filter.placement": "kalman", "sensor.noise": "uniform"}, {"filter.placement": "observer"},
    {"filter.placement": "feedback"}, {"filter.placement": "command"},
    {"simulation.axes": ["x", "z"], "trajectory.preset": "thesis-2d"})]


@FUZZ
@given(st.one_of(st.sampled_from(LOOP_SCENARIOS), anything), st.one_of(st.none(), anything),
       st.integers(0, len(LOOP_SCENARIOS) - 1))
def test_build_loop_initial_state_and_drawing(scenario, extra, other):
    loop = outcome(mc.build_loop, scenario)
    if loop is REFUSED:
        return
    x0 = outcome(mc.initial_state, scenario, loop, extra)
    if x0 is not REFUSED:
        assert np.shape(x0) == (loop.nstates,) and finite(x0)
    # a loop and a scenario that do not belong together, or not a loop at all
    outcome(mc.initial_state, LOOP_SCENARIOS[other], loop)
    outcome(mc.initial_state, scenario, extra)
    for draw_ in (mc.connections, mc.diagram_dot, mc.diagram_mermaid):
        got = outcome(draw_, loop)
        assert got is not REFUSED and got is not None, draw_.__name__
        assert outcome(draw_, extra) is REFUSED, f"{draw_.__name__}({extra!r}) was not refused"


@FUZZ
@given(st.one_of(changes(max_keys=2, keys=SHORT_KEYS), changes(max_keys=2, keys=SHORT_KEYS, wild=False),
                 st.just({})),
       st.sampled_from(["batched", "python-control", "batched", "numpy", "", None, 3]))
def test_simulate_a_short_run(change, engine):
    sc = short_run_scenario(change)
    if sc is REFUSED:
        return
    got = outcome(mc.simulate, sc, engine=engine)
    if engine in ("batched", "python-control"):
        assert got is not REFUSED, f"a valid scenario refused: {change!r}"
    if got is REFUSED:
        return
    assert isinstance(got, mc.SimulationResult)
    RAN["simulate"] += 1
    check_metrics(got.metrics, change)
    n_t = len(got.response.time)
    assert 1 <= n_t <= sc.simulation.n_steps + 1
    p = mc.signal(got.response, "p")
    assert p.shape == (sc.n_axes, n_t)
    if not got.metrics["diverged"]:
        assert n_t == sc.simulation.n_steps + 1 and finite(p)


@FUZZ
@given(st.lists(st.one_of(changes(max_keys=2, keys=SHORT_KEYS, wild=False), st.just({})), min_size=0, max_size=3),
       st.one_of(st.just(("p", "p_d", "u_sat")), st.just(("p", "p_d", "u_sat")),
                 st.lists(st.sampled_from(list(mc.LOOP_OUTPUTS) + ["x", ""]), max_size=3), anything),
       st.one_of(st.none(), st.none(), st.none(), anything))
def test_simulate_batch_of_short_runs(member_changes, record, junk):
    members = [sc for sc in map(short_run_scenario, member_changes) if sc is not REFUSED]
    if junk is not None:
        members.append(junk)                     # not a Scenario: refused, whatever else is there
    got = outcome(mc.simulate_batch, members, record=record)
    if got is REFUSED:
        return
    assert isinstance(got, mc.BatchResult)
    RAN["simulate_batch"] += 1
    B, n_t = len(members), len(got.time)
    for name, values in got.signals.items():
        assert np.shape(values)[1:] == (B, n_t), (name, np.shape(values))
    check_metrics({k: np.asarray(v) for k, v in got.metrics.items()}, member_changes)


LOOP = mc.build_loop(SHORT)
X0 = mc.initial_state(SHORT, LOOP)
PARAM_NAMES = list(LOOP.params)


@st.composite
def batch_params(draw):
    kind = draw(st.integers(-1, 4))
    if kind == -1:
        return None
    if kind == 0:
        return draw(st.one_of(st.none(), anything))
    names = st.one_of(st.sampled_from(PARAM_NAMES), st.sampled_from(JUNK_KEYS))
    value = lambda name: st.one_of(plausible_values(name), st.lists(plausible_values(name), max_size=3),  # noqa: E731
                                   hnp.arrays(np.float64, st.integers(0, 3), elements=floats_any))
    if kind <= 2:
        keys = draw(st.lists(names, max_size=3, unique=True))
        return {k: draw(value(k)) for k in keys}
    return [{k: draw(plausible_values(k)) for k in draw(st.lists(names, max_size=2, unique=True))}
            for _ in range(draw(st.integers(0, 3)))]


# Half of each draw valid, half hostile: so that about an eighth of the calls run.
x0s = st.one_of(st.just(X0), st.one_of(st.builds(lambda b: np.repeat(X0[:, None], b, axis=1), st.integers(0, 3)),
                arrays_any, st.just(X0[:-1]), st.just(np.full_like(X0, np.nan)), st.just(X0.tolist()), anything))
T = SHORT.simulation.times
timepts = st.one_of(st.just(T), st.one_of(st.just(T[:1]), st.just(T[:0]), st.just(T[::-1]), st.just(T * 2),
                                          st.just(T + 1e-3), st.just(T.tolist()), st.just(np.array([0.0, math.nan])),
                                          arrays_any, anything))


@settings(FUZZ, max_examples=100)
@given(batch_params(), x0s, timepts,
       st.one_of(st.none(), st.none(), st.lists(st.sampled_from(list(mc.LOOP_OUTPUTS) + ["x"]), max_size=3),
                 anything))
def test_batch_response_on_any_arguments(params, x0, t, record):
    got = outcome(mc.batch_response, LOOP, t, x0, params=params, record=record)
    if got is REFUSED:
        return
    assert isinstance(got, mc.BatchResult)
    RAN["batch_response"] += 1
    n_t = len(got.time)
    assert n_t == len(np.asarray(t)) and n_t >= 1
    B = {np.shape(v)[1] for v in got.signals.values()}
    assert len(B) == 1 and B.pop() >= 1, {k: np.shape(v) for k, v in got.signals.items()}
    for name, values in got.signals.items():
        assert np.shape(values)[-1] == n_t, name


@settings(FUZZ, max_examples=30)
@given(st.one_of(st.dictionaries(SHORT_KEYS, st.lists(st.none(), min_size=1, max_size=2), max_size=2).flatmap(
    lambda d: st.fixed_dictionaries({k: st.lists(plausible_values(k), min_size=1, max_size=2) for k in d})),
    st.none(), anything),
    st.one_of(st.none(), st.integers(-1, 3), st.lists(st.integers(-1, 3), max_size=3), anything),
    st.one_of(st.just(250), st.integers(-1, 3), anything))
def test_sweep_over_a_tiny_grid(grid, seeds, batch_size):
    got = outcome(mc.sweep, SHORT, grid, seeds=seeds, batch_size=batch_size)
    if got is not REFUSED:
        assert isinstance(got, mc.SweepTable)


# ---------------------------------------------------------------------------------- block functions
@FUZZ
@given(numeric_any, numeric_any, st.one_of(st.booleans(), st.sampled_from([0, 1, None, "norm"])))
def test_saturate(u, u_max, norm):
    got = outcome(mc.saturate, u, u_max, norm)
    if got is REFUSED:
        return
    assert np.shape(got) == np.shape(u)
    if finite(u) and not np.any(np.asarray(u_max, dtype=float) < 0):
        assert finite(got), (u, u_max, norm)
        assert np.all(np.abs(got) <= np.abs(np.asarray(u, dtype=float)) + 0.0)


@FUZZ
@given(st.tuples(st.sampled_from(["none", "uniform", "gaussian", "x", ""]), floats_any),
       st.one_of(st.integers(-2, 50), ints_any, st.sampled_from([2.0, 2.5, math.nan, np.int64(3)])),
       st.one_of(st.integers(-1, 3), st.sampled_from([2**40, 1.0, np.int8(2)])),
       st.builds(np.random.default_rng, st.integers(0, 5)))
def test_noise_table(sensor, n_samples, n_axes, rng):
    sensor = outcome(mc.Sensor, *sensor)
    if sensor is REFUSED:
        return
    got = outcome(mc.noise_table, sensor, n_samples, n_axes, rng)
    if got is not REFUSED:
        assert isinstance(got, np.ndarray) and got.shape == (n_axes, n_samples) and finite(got)


def _trajectory(start, segments):
    return mc.Trajectory(tuple(start), tuple(mc.Segment(tuple(to), d) for to, d in segments))


#: A preset, or (start, [(to, duration), ...]) to be built in the test (a refusal there is an ending).
trajectories = st.one_of(
    st.sampled_from(list(mc.TRAJECTORY_PRESETS)),
    st.tuples(st.lists(floats_any, min_size=1, max_size=2),
              st.lists(st.tuples(st.lists(floats_any, min_size=1, max_size=2), floats_any), max_size=3)),
)


@FUZZ
@given(trajectories, numeric_any)
def test_evaluate_trajectory(traj, t):
    traj = outcome(mc.trajectory_preset, traj) if isinstance(traj, str) else outcome(_trajectory, *traj)
    if traj is REFUSED:
        return
    got = outcome(mc.evaluate_trajectory, traj, t)
    if got is REFUSED:
        return
    p_d, v_d, a_d = got
    assert np.shape(p_d) == np.shape(v_d) == np.shape(a_d)
    n = len(traj.start)
    assert np.shape(p_d)[0] == n
    if finite(t):
        assert finite(p_d) and finite(v_d) and finite(a_d), (traj, t)


@FUZZ
@given(st.lists(st.one_of(floats_any, floats_any, st.integers(-3, 3)), min_size=3, max_size=7))
def test_quintic_coefficients(args):
    got = outcome(mc.quintic_coefficients, *args)
    if got is not REFUSED:
        assert np.shape(got)[0] == 6 and finite(got), args


metric_arrays = st.one_of(arrays_any, st.just(np.zeros((1, 6))), st.just(np.full((1, 6), np.nan)),
                          st.just(np.zeros((2, 3, 6))))


@FUZZ
@given(st.one_of(st.just(T), arrays_any), metric_arrays, metric_arrays, metric_arrays,
       st.one_of(st.just([0.0, 0.004, 0.01]), arrays_any), st.one_of(st.none(), floats_any, arrays_any),
       st.booleans(), st.one_of(st.none(), arrays_any))
def test_compute_metrics(t, p_d, p, u_sat, bounds, u_max, norm_limit, clearance):
    got = outcome(mc.compute_metrics, t, p_d, p, u_sat, bounds, u_max=u_max, norm_limit=norm_limit,
                  clearance=clearance)
    if got is not REFUSED:
        assert set(got) == set(mc.METRIC_KEYS)


PHYSICS = [(mc.bead_volume, 1), (mc.bead_mass, 2), (mc.apparent_weight, 3), (mc.drag_force, 4),
           (mc.magnetic_force, 3), (mc.reynolds_number, 4), (mc.flow_speed, 4), (mc.disturbance_force, 3),
           (mc.lowpass_alpha, 2)]


@pytest.mark.parametrize("f,n_args", PHYSICS, ids=[f.__name__ for f, _ in PHYSICS])
@settings(FUZZ, max_examples=40)
@given(data=st.data())
def test_physics_functions_on_any_floats(f, n_args, data):
    args = data.draw(st.lists(floats_any, min_size=n_args, max_size=n_args))
    got = outcome(f, *args)
    if got is REFUSED:
        return
    assert isinstance(got, (float, np.floating, np.ndarray)), (f.__name__, args, got)
    if all(math.isfinite(a) and 1e-12 <= a <= 1e6 for a in args):    # physical values: a finite answer
        assert finite(got), (f.__name__, args, got)


def test_the_api_fuzzer_ran_the_loop():
    # Runs after the fuzzers above (pytest keeps the file's order).
    if not any(RAN.values()):
        pytest.skip("the fuzzers did not run in this session (run the whole file)")
    print(f"API fuzzer: runs that were not refused {RAN}")
    assert all(n >= 5 for n in RAN.values()), RAN
