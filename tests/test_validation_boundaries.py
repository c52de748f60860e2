"""Issue 21: every documented bound of every scenario key, exactly at the limit and one ulp past it.

The bounds are not listed here: they are read from each key's documentation (``key_descriptions()``, the
text ``mrcontrol defaults`` prints, from the sections' numpydoc): ``(> 0)`` and ``(>= 0)``, ``in (0, 1)``,
``(1e-6 to 1)`` (inclusive), with a named constant (``MIN_BEAD_RADIUS``, ``MAX_SUBSTEPS``, …) looked up in
the package. For each bound:

* the value exactly at the limit is accepted when the documented range includes it and refused when it
  does not (a ``>`` written for ``>=``, or the reverse, fails here);
* the value one ulp past the limit (``math.nextafter``; 1 for an integer) is refused;
* a refusal is a :class:`~mrcontrol.errors.ParameterError` whose message names the key and the value.

Both ways in are checked: the scenario (``Scenario.updated``) and, for a key that is a loop parameter, the
loop's ``params`` (the blocks' own ``prepare`` validates them again, with code of its own).
"""

import math
import re

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol import limits
from mrcontrol.errors import ParameterError
from mrcontrol.toml_text import key_descriptions

#: Keys whose documented range is not a bound of the value itself, with the reason.
NOT_A_VALUE_BOUND = {
    "simulation.duration": "its range counts periods (duration / sample_time), checked below",
    "trajectory.start": "a position per axis: at ±1 m the path also leaves the vessel (tests/test_hostile.py)",
    "trajectory.segments": "the moves: their fields are the keys trajectory.segments.*",
    "trajectory.segments.to": "a position per axis, as trajectory.start",
    "vessel.point": "a position per axis, as trajectory.start",
}


def _constant(text):
    """A bound as written: a number, ``2**63 - 1``, or a constant of the package (any loaded module)."""
    import sys
    text = text.strip()
    if re.fullmatch(r"[A-Z_][A-Z0-9_]*", text):
        for name, mod in sorted(sys.modules.items()):
            if (name == "mrcontrol" or name.startswith("mrcontrol.")) and hasattr(mod, text):
                return getattr(mod, text)
        raise AssertionError(f"the documented bound {text} is not a constant of the package")
    if re.fullmatch(r"[0-9.eE+\-* ]+", text):
        return eval(text, {"__builtins__": {}})       # only digits and operators: "2**63 - 1"
    return None


def documented_bounds(doc):
    """[(limit, inclusive, side)] from a key's documentation; side -1 for a lower bound, +1 for upper."""
    for m in re.finditer(r"\(([^()]*(?:\([^()]*\)[^()]*)*)\)", doc):      # one level of nested (...)
        inner = m.group(1)
        if inner.startswith((">=", ">")):
            value = _constant(re.split(r"[,;]", inner.lstrip(">= "), maxsplit=1)[0])
            if value is not None:
                return [(value, inner.startswith(">="), -1)]
        rng = re.match(r"([^,;]+?) to ([^,;]+)", inner)
        if rng and _constant(rng.group(1)) is not None and _constant(rng.group(2)) is not None:
            return [(_constant(rng.group(1)), True, -1), (_constant(rng.group(2)), True, +1)]
    m = re.search(r"in ([(\[])([^,]+), ([^)\]]+)([)\]])", doc)
    if m and _constant(m.group(2)) is not None:
        return [(_constant(m.group(2)), m.group(1) == "[", -1), (_constant(m.group(3)), m.group(4) == "]", +1)]
    return []


def _past(value, side):
    if isinstance(value, int):
        return value + side
    return math.nextafter(float(value), math.inf * side)


#: Other values a key needs so that the one at its limit is judged alone (a run must fit its period...).
def _context(key, value):
    if key == "simulation.sample_time":
        return {"simulation.duration": 10 * float(value), "blood.flow.frequency": 0.1}   # under 1/(2 L)
    if key == "blood.flow.frequency":
        return {"blood.flow.amplitude": 0.0}           # a steady flow: no Nyquist frequency to stay under
    return {}


def _scenario(key, value):
    if key.startswith("trajectory.segments."):
        field = key.rpartition(".")[2]
        seg = {"to": [0.01], "duration": 1.5, field: value}
        return mr.Scenario().updated({"trajectory.segments": [seg]})
    return mr.Scenario().updated({**_context(key, value), key: value})


def _name_pattern(key):
    section, _, field = key.rpartition(".")
    return re.escape(section) + r"(\[\d+\])?\." + re.escape(field) + r"(\[\d+\])? = "


CASES = []
for _key, _doc in key_descriptions().items():
    if _key in NOT_A_VALUE_BOUND:
        continue
    for _limit, _inclusive, _side in documented_bounds(_doc):
        CASES.append((_key, _limit, _inclusive, _side))
IDS = [f"{k}-{'min' if s < 0 else 'max'}" for k, _, _, s in CASES]


def test_every_key_whose_documentation_states_a_range_is_checked():
    for key, doc in key_descriptions().items():
        if any(s in doc for s in ("(>", " to ", "in (", "in [")) and key not in NOT_A_VALUE_BOUND:
            assert documented_bounds(doc), f"{key}: its documented range is not read: {doc}"


def test_the_bounds_are_read_from_the_documentation():
    keys = {k for k, *_ in CASES}
    for key in ("controller.Gbar", "controller.gamma", "blood.drag_scale", "bead.radius", "simulation.sample_time",
                "simulation.substeps", "simulation.seed", "filter.process_noise", "actuator.u_max"):
        assert key in keys, key
    assert documented_bounds("float: in (0, 1). Default 0.6.") == [(0, False, -1), (1, False, 1)]
    assert documented_bounds("float: x (>= MAX_SUBSTEPS)") == [(limits.MAX_SUBSTEPS, True, -1)]
    assert documented_bounds("int: (0 to 2**63 - 1).") == [(0, True, -1), (2**63 - 1, True, 1)]


@pytest.mark.parametrize("key, limit, inclusive, side", CASES, ids=IDS)
def test_the_scenario_at_the_limit_and_one_ulp_past(key, limit, inclusive, side):
    if inclusive:
        _scenario(key, limit)                                          # accepted
    else:
        with pytest.raises(ParameterError, match=_name_pattern(key)):
            _scenario(key, limit)
    past = _past(limit, side)
    with pytest.raises(ParameterError, match=_name_pattern(key) + re.escape(repr(past))):
        _scenario(key, past)


def _loops():
    out = {}
    for placement in ("none", "feedback", "velocity", "kalman", "observer"):
        sc = mr.Scenario().updated({"filter.placement": placement, "simulation.duration": 0.004,
                                    "sensor.noise": "uniform"})
        loop = mr.build_loop(sc)
        out[placement] = (sc, loop, mr.initial_state(sc, loop))
    return out


LOOPS = _loops()
PARAM_CASES = [(p, *c) for c in CASES for p, (_, loop, _) in LOOPS.items() if c[0] in loop.params]
PARAM_IDS = [f"{p}-{k}-{'min' if s < 0 else 'max'}" for p, k, _, _, s in PARAM_CASES]


@pytest.mark.parametrize("placement, key, limit, inclusive, side", PARAM_CASES, ids=PARAM_IDS)
def test_a_loop_parameter_at_the_limit_and_one_ulp_past(placement, key, limit, inclusive, side):
    sc, loop, x0 = LOOPS[placement]
    T = sc.simulation.times
    ctx = {k: v for k, v in _context(key, limit).items() if k in loop.params}

    def run(value):
        return mr.batch_response(loop, T, x0, params={**ctx, key: value})

    with np.errstate(all="ignore"):
        if inclusive:
            run(limit)
        else:
            with pytest.raises(ParameterError, match=_name_pattern(key)):
                run(limit)
        with pytest.raises(ParameterError, match=_name_pattern(key)):
            run(_past(limit, side))


def test_every_loop_parameter_with_a_bound_is_checked_through_params():
    bounded = {k for k, *_ in CASES}
    for placement, (_, loop, _) in LOOPS.items():
        for key in loop.params:
            if key in bounded:
                assert any(p == placement and k == key for p, k, *_ in PARAM_CASES), (placement, key)


@pytest.mark.parametrize("sample_time", [0.002, 1.0])
def test_the_duration_at_one_period_and_at_max_steps(sample_time):
    L = sample_time
    base = mr.Scenario().updated({"blood.flow.frequency": 0.1})           # under 1/(2 L)
    assert base.updated({"simulation.sample_time": L, "simulation.duration": L}).simulation.n_steps == 1
    top = limits.MAX_STEPS * L
    assert base.updated({"simulation.sample_time": L, "simulation.duration": top}).simulation.n_steps \
        == limits.MAX_STEPS
    with pytest.raises(ParameterError, match=r"simulation\.duration = "):
        base.updated({"simulation.sample_time": L, "simulation.duration": (limits.MAX_STEPS + 1) * L})


@pytest.mark.parametrize("sample_time", [0.002, 1e-6])
def test_the_filter_time_constant_at_its_floor_of_sample_times(sample_time):
    # the floor is relative to the period (scenario.MIN_TIME_CONSTANT_PERIODS), not a documented constant
    from mrcontrol.scenario import MIN_TIME_CONSTANT_PERIODS
    base = {"simulation.sample_time": sample_time, "simulation.duration": 10 * sample_time,
            "blood.flow.frequency": 0.1}
    low = sample_time * MIN_TIME_CONSTANT_PERIODS
    assert mr.Scenario().updated({**base, "filter.time_constant": low}).filter.time_constant == low
    with pytest.raises(ParameterError, match=r"filter\.time_constant = " + re.escape(repr(math.nextafter(low, 0)))):
        mr.Scenario().updated({**base, "filter.time_constant": math.nextafter(low, 0)})
