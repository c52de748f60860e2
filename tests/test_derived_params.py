"""Issue 21: every loop parameter, changed per member, gives the loop built with that value.

A block may derive a value from a key that belongs to another section: the Kalman filter's and the
observer's R from ``sensor.*``, the observer's b̄ from ``controller.Gbar``, the filtered differentiator's
T_c from ``filter.time_constant``. A block that reads such a value from the scenario it was built from,
instead of the member's parameters, runs every member with the build-time value, and a test that varies
each key on one placement only does not see it.

So, for every filter placement of :data:`mrcontrol.PLACEMENTS`, in one and in two axes, and for EVERY key
of ``loop.params`` (read from the live loop, not listed by hand), a member whose value differs must equal
the loop *built* from ``Scenario.updated({key: value})``:

* in the batched runner (``mrcontrol.batch_response`` with one dict of values per member), to 1e-12;
* through python-control (``control.input_output_response(loop, ..., params={key: value})`` on the loop
  built once, so the adapter's memo of prepared values is crossed from key to key), to 1e-12.

The changed value is chosen from the default by :func:`changed_value` (a number x 1.3, an integer + 1,
a bool negated, a string the next of its allowed choices as the validation message lists them), so a
key added later is covered without editing this file; an optional key left unset (None) needs an entry
in :data:`SET_VALUES`, and the test says so. Each member is also checked to differ from the unchanged
run, so that a key the short run does not feel cannot pass unseen (:data:`INERT` lists the exceptions,
with the reason). Each member starts from its own scenario's ``initial_state`` (the Kalman filter's P_0
comes from R, the observer's d̂_0 from the model): that is structure, not a parameter.
"""

import re

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.errors import ParameterError

#: The run: 30 periods, with everything on that makes each key matter that early: noise, a binding
#: limit (so the anti-windup keys act), a disturbance from 10 ms.
BASE = {"simulation.duration": 0.06, "sensor.noise": "uniform", "sensor.amplitude": 1e-4, "simulation.seed": 5,
        "actuator.u_max": 0.03, "controller.Kaw": 1.0, "disturbance.force": -2.5e-6,
        "disturbance.start": 0.01}
DIMS = {"1-D": {}, "2-D": {"trajectory.preset": "thesis-2d"}}

#: The value an optional key takes when it is changed from unset (None); a new optional key must be added.
SET_VALUES = {"actuator.u_max": 0.03, "filter.measurement_variance": 1.3 * 1e-4**2 / 3.0,
              "filter.input_gain": 1300.0}
#: Keys that rightly leave this short run unchanged, with the reason.
INERT = {}
SCALE = 1.3
TOL = 1e-12


def _choices(key, value):
    """The allowed strings of a choice key, as its validation message lists them."""
    try:
        mr.Scenario().updated({key: "\0"})
    except ParameterError as err:
        return re.findall(r"'([^']*)'", str(err).split("must be one of", 1)[1])
    raise AssertionError(f"{key}: a string key that takes any string; add a rule for it")


def changed_value(key, value, n_axes):
    """A valid value of ``key`` other than ``value``, chosen by its type."""
    if value is None:
        assert key in SET_VALUES, f"{key} is unset by default: add the value it takes when set to SET_VALUES"
        return SET_VALUES[key]
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        if value == 0.0:
            raise AssertionError(f"{key} = 0 in the base run: x {SCALE} does not change it; give BASE a value")
        section, _, name = key.rpartition(".")
        if section == "controller" and name in mr.Controller.PER_AXIS and n_axes > 1:   # per axis: the last changed
            return [value] * (n_axes - 1) + [value * SCALE]
        return value * SCALE
    if isinstance(value, str):
        opts = _choices(key, value)
        return opts[(opts.index(value) + 1) % len(opts)]
    if isinstance(value, tuple):
        return [v * SCALE for v in value]
    raise AssertionError(f"{key} = {value!r}: no rule for a {type(value).__name__}")


def _case(placement, dim):
    sc = mr.Scenario().updated({**BASE, **DIMS[dim], "filter.placement": placement})
    loop = mr.build_loop(sc)
    changes = {k: changed_value(k, v, sc.n_axes) for k, v in loop.params.items()}
    return sc, loop, changes


#: Every placement in 1-D and 2-D; plain ``pytest`` runs the 2-D cases of the estimators only (the observer's
#: b̄ is derived per axis from Ḡ there), the others are marked slow (CI runs them).
PAIRS = [(p, d) for p in mr.PLACEMENTS for d in DIMS]
CASES = [pytest.param(p, d, id=f"{p}-{d}", marks=() if d == "1-D" or p in ("kalman", "observer") else pytest.mark.slow)
         for p, d in PAIRS]


def _same(got, want, what):
    np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL * np.max(np.abs(want), initial=1e-300),
                               err_msg=what)


@pytest.mark.parametrize("placement, dim", CASES)
def test_every_parameter_per_member_equals_the_rebuilt_loop(placement, dim):
    sc, loop, changes = _case(placement, dim)
    T = sc.simulation.times
    keys = list(changes)
    scenarios = [sc.updated({k: changes[k]}) for k in keys]
    x0 = np.stack([mr.initial_state(s, loop) for s in [sc] + scenarios], axis=1)
    batch = mr.batch_response(loop, T, x0, params=[{}] + [{k: changes[k]} for k in keys])
    base = {s: batch.signals[s][:, 0] for s in batch.signals}
    for i, (key, s) in enumerate(zip(keys, scenarios), start=1):
        rebuilt = mr.build_loop(s)
        ref = mr.batch_response(rebuilt, T, mr.initial_state(s, rebuilt))
        what = f"{placement} {dim}: {key} = {changes[key]!r}"
        for name, want in ref.signals.items():
            _same(batch.signals[name][:, i], want[:, 0], f"{what}, batched member, signal {name}")
        differs = any(not np.array_equal(batch.signals[n][:, i], base[n]) for n in base)
        assert differs or key in INERT, f"{what}: the run does not change; make BASE let it act"


@pytest.mark.parametrize("placement, dim", CASES)
def test_every_parameter_through_python_control_equals_the_rebuilt_loop(placement, dim):
    sc, loop, changes = _case(placement, dim)
    T = sc.simulation.times
    for key, value in changes.items():            # one loop, one key after another: the memo is crossed
        s = sc.updated({key: value})
        rebuilt = mr.build_loop(s)
        x0 = mr.initial_state(s, rebuilt)
        ref = mr.batch_response(rebuilt, T, x0)
        got = control.input_output_response(loop, T, 0, x0, params={key: value})
        what = f"{placement} {dim}: {key} = {value!r} through params"
        for j, label in enumerate(loop.output_labels):
            name, axis = label[:-1].split("[")
            _same(got.outputs[j], ref.signals[name][int(axis), 0], f"{what}, output {label}")


def test_the_values_are_chosen_by_type():
    assert changed_value("controller.Gbar", 0.001, 1) == pytest.approx(0.0013)
    assert changed_value("controller.Gbar", 0.001, 2) == [0.001, pytest.approx(0.0013)]
    assert changed_value("simulation.seed", 5, 1) == 6
    assert changed_value("controller.tdc_antiwindup", False, 1) is True
    assert changed_value("sensor.noise", "uniform", 1) == "gaussian"
    assert changed_value("sensor.noise", "gaussian", 1) == "none"
    assert changed_value("controller.law", "tdc-tsm", 1) == "tdc"
    assert changed_value("filter.input_gain", None, 1) == SET_VALUES["filter.input_gain"]
    with pytest.raises(AssertionError, match="SET_VALUES"):
        changed_value("a.new_optional_key", None, 1)


def test_the_cases_cover_every_placement_and_the_derived_keys():
    assert {p for p, _ in PAIRS} == set(mr.PLACEMENTS)
    keys = {p: set(_case(p, "1-D")[1].params) for p in ("kalman", "observer", "velocity")}
    # the keys another block derives a value from are parameters of the deriving block's loop
    assert {"sensor.noise", "sensor.amplitude", "filter.measurement_variance"} <= keys["kalman"]
    assert {"controller.Gbar", "filter.input_gain", "sensor.amplitude"} <= keys["observer"]
    assert "filter.time_constant" in keys["velocity"]
