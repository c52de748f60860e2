"""Issue 11: batch members may differ in every parameter value, and each equals its own simulate().

The keys are not written out by hand: :func:`member_keys` flattens ``Scenario().to_dict()`` into dotted
keys, adds the optional keys that ``to_dict`` leaves out when unset, and removes the structural ones
(those ``mrcontrol.batch.structure_key`` reads, which a batch refuses to mix). A key added to the scenario
later therefore lands in the parametrisation by itself; if it has a numeric non-zero default it is tested
with the generic rule (default x 0.8, x 1, x 1.25 on the default base), otherwise
``test_every_member_key_has_a_rule`` fails and names it until a rule is added to ``RULES``.

Which string / bool choices are structural was read from ``batch.structure_key`` and the blocks' parameters
(``loop.params``):

* ``controller.law`` is per member: ``control_gains`` turns it into ``Ktsm = 0`` for ``tdc``, and the
  controller's prepared gains are stacked per member; ``structure_key`` does not read it.
* ``controller.tdc_antiwindup`` is per member: it becomes the 0.0 / 1.0 number ``g.tdc_antiwindup``,
  stacked per member.
* ``sensor.noise`` is per member: the noise source draws each member's table from its own sensor and seed.
* ``controller.acceleration_estimate``, ``actuator.limit`` and ``filter.placement`` are structural
  (``structure_key`` reads them; the loop is built from member 0): excluded, and
  ``test_structural_keys_are_refused`` checks that a batch refuses to mix them.
"""

import numpy as np
import pytest

import mrcontrol
from mrcontrol.batch import structure_key
from mrcontrol.errors import ParameterError

#: Keys that may be absent from ``Scenario().to_dict()`` but can be set (None when unset).
OPTIONAL_KEYS = ("actuator.u_max", "filter.measurement_variance", "filter.initial_covariance",
                 "filter.input_gain", "vessel.direction", "vessel.point")

#: Keys read by ``mrcontrol.batch.structure_key`` (directly, or through ``sc.axes`` / ``sc.geometry``):
#: a batch's members must agree in them. ``trajectory`` is the whole section (start, segments, preset);
#: the flow function is not a dotted key (``to_dict`` leaves it out).
STRUCTURAL_KEYS = frozenset({
    "simulation.axes", "simulation.sample_time", "simulation.duration", "simulation.substeps",
    "trajectory.start", "trajectory.segments", "trajectory.preset",
    "controller.acceleration_estimate", "actuator.limit", "filter.placement",
    "vessel.direction", "vessel.point",
})

DURATION = 0.1          # s: 50 periods
EARLY = 0.02            # s: the disturbance start used when a base needs the disturbance within the run
U_MAX = 0.06            # T/m: binds in the start-up of the default run (|u| reaches 0.0914 T/m by 0.1 s)
NOISE = {"sensor.noise": "uniform", "sensor.amplitude": 1e-4, "simulation.seed": 3}
KALMAN = {**NOISE, "filter.placement": "kalman"}
OBSERVER = {**NOISE, "filter.placement": "observer"}
SATURATING = {"actuator.u_max": U_MAX}
DISTURBED = {"disturbance.force": -2.5e-6, "disturbance.start": EARLY}


def _flatten(data, prefix=""):
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def member_keys():
    """Every dotted scenario key that may differ between batch members, generated from the scenario."""
    keys = list(_flatten(mrcontrol.Scenario().to_dict()))
    keys += [k for k in OPTIONAL_KEYS if k not in keys]
    return [k for k in keys if k not in STRUCTURAL_KEYS]


def _scaled(default, lo=None, hi=None):
    vals = [default * 0.8, default, default * 1.25]
    assert all((lo is None or v > lo) and (hi is None or v < hi) for v in vals)
    return vals


# key -> (base changes, the three member values). A base makes the key matter in a short run.
R_UNIFORM = 1e-4**2 / 3.0       # Kalman R of the uniform +-0.1 mm sensor
RULES = {
    # the seed and the noise itself only matter with noise on
    "simulation.seed": (NOISE, [0, 1, 2]),
    "sensor.noise": ({"sensor.amplitude": 1e-4}, ["none", "uniform", "gaussian"]),
    "sensor.amplitude": (NOISE, _scaled(1e-4)),
    # choices with two values: the third member repeats the first (it must equal its own run too)
    "controller.law": ({}, ["tdc", "tdc-tsm", "tdc"]),
    # TDC anti-windup only acts while the command saturates
    "controller.tdc_antiwindup": ({**SATURATING, **DISTURBED}, [False, True, False]),
    # the TSM anti-windup gain defaults to 0 (x 0.8 would not change it) and only acts when saturating
    "controller.Kaw": ({**SATURATING, **DISTURBED}, [0.0, 1.0, 2.0]),
    "controller.gamma": ({}, _scaled(0.6, 0.0, 1.0)),
    "actuator.u_max": ({}, [U_MAX * 0.8, U_MAX, U_MAX * 1.25]),
    "disturbance.force": ({"disturbance.start": EARLY}, _scaled(-2.5e-6)),
    "disturbance.start": ({"disturbance.force": -2.5e-6}, _scaled(EARLY)),
    "filter.measurement_variance": (KALMAN, _scaled(R_UNIFORM)),
    "filter.process_noise": (KALMAN, _scaled(3e5)),
    "filter.initial_covariance": (KALMAN, [[R_UNIFORM * f, 1e-4 * f, 1e2 * f] for f in (0.8, 1.0, 1.25)]),
    # the observer's input gain (None: 1/Gbar = 1000) and where its d starts
    "filter.input_gain": (OBSERVER, [None, 800.0, 1250.0]),
    "filter.prior": (OBSERVER, ["none", "model", "none"]),
    # vessel.radius enters no block, only the wall clearance: judged on that metric (METRIC_ONLY)
    "vessel.radius": ({}, _scaled(1e-3)),
}

#: filter.time_constant acts in four placements, each through a different kernel (yfilt, ufilt, or the
#: controller's filtered differentiators): every one is checked.
TIME_CONSTANT_BASES = [{**NOISE, "filter.placement": p} for p in ("feedback", "command", "velocity", "acceleration")]


def _cases(key):
    """[(base changes, values)] for ``key``; the generic rule for a numeric non-zero default."""
    if key == "filter.time_constant":
        return [(b, _scaled(0.01)) for b in TIME_CONSTANT_BASES]
    if key in RULES:
        return [RULES[key]]
    default = mrcontrol.Scenario().value(key)
    if isinstance(default, (int, float)) and not isinstance(default, bool) and default != 0:
        return [({}, _scaled(default))]
    return None


MEMBER_KEYS = member_keys()


def test_member_keys_are_generated_from_the_scenario():
    keys = set(MEMBER_KEYS)
    for k in ("controller.Gbar", "blood.flow.mean", "bead.radius", "filter.process_noise", "simulation.seed",
              "actuator.u_max", "filter.measurement_variance", "filter.initial_covariance",
              "controller.law", "controller.tdc_antiwindup", "sensor.noise"):
        assert k in keys, k
    for k in ("simulation.duration", "simulation.sample_time", "simulation.substeps", "simulation.axes",
              "trajectory.start", "trajectory.segments", "controller.acceleration_estimate",
              "actuator.limit", "filter.placement", "vessel.direction", "vessel.point"):
        assert k not in keys, k
    assert len(MEMBER_KEYS) == len(keys)
    # every generated key is a real scenario key
    for k in MEMBER_KEYS:
        mrcontrol.Scenario().value(k)


def test_every_member_key_has_a_rule():
    missing = [k for k in MEMBER_KEYS if _cases(k) is None]
    assert not missing, f"add a base and three values to RULES for {missing}"


def _base(changes):
    return mrcontrol.Scenario().updated({"simulation.duration": DURATION, **changes})


def _assert_same(a, b, what):
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=what)


#: Keys that no block reads, so no base lets them change p or u_sat: they are judged on this metric.
#: vessel.radius enters only the wall clearance (R - r - d), not the dynamics.
METRIC_ONLY = {"vessel.radius": "min_wall_clearance_mm"}


def _differ(batch, i, j, key):
    if key in METRIC_ONLY:
        m = batch.metrics[METRIC_ONLY[key]]
        return m[i] != m[j]
    return any(not np.array_equal(batch.signals[s][:, i], batch.signals[s][:, j]) for s in ("p", "u_sat"))


def _check_members(members, values, where, key=None):
    """Each member of one batch equals its own simulate() (p, u_sat, p_hat with Kalman, every metric),
    and members with different values differ (so a runner giving all members member 0's value fails)."""
    kalman = members[0].filter.placement == "kalman"
    record = ["p", "u_sat"] + (["p_hat"] if kalman else [])
    batch = mrcontrol.simulate_batch(members, record=record)
    for i, (m, v) in enumerate(zip(members, values)):
        single = mrcontrol.simulate(m, engine="python-control")
        what = f"{where}: member {i} ({v!r})"
        _assert_same(batch.time, single.response.time, f"{what} time")
        for s in record:
            _assert_same(batch.signals[s][:, i], mrcontrol.signal(single.response, s), f"{what} signal {s}")
        for name, value in single.metrics.items():
            _assert_same(batch.metrics[name][i], value, f"{what} metric {name}")
    for i in range(len(values)):
        for j in range(i + 1, len(values)):
            if values[i] != values[j]:
                assert _differ(batch, i, j, key), f"{where}: {values[i]!r} and {values[j]!r} give the same result"


@pytest.mark.parametrize("key", MEMBER_KEYS, ids=MEMBER_KEYS)
def test_member_equals_its_own_run(key):
    cases = _cases(key)
    if cases is None:
        pytest.fail(f"no rule for {key}: see test_every_member_key_has_a_rule")
    for base_changes, values in cases:
        base = _base(base_changes)
        members = [base.updated({key: v}) for v in values]
        assert len({repr(structure_key(m)) for m in members}) == 1      # a parameter, not structure
        _check_members(members, values, f"{key} in base {base_changes}", key)


# Structural keys: a batch refuses members that differ in them (so they are rightly not member keys).
STRUCTURAL_CHANGES = [
    ("simulation.duration", {}, 0.2),
    ("simulation.sample_time", {}, 0.001),
    ("simulation.substeps", {}, 4),
    ("trajectory.start", {}, [0.001]),
    ("trajectory.segments", {}, [{"to": [0.01], "duration": 1.0}]),
    ("controller.acceleration_estimate", {}, "central"),
    ("actuator.limit", {"actuator.u_max": U_MAX}, "norm"),
    ("filter.placement", {}, "kalman"),
]


@pytest.mark.parametrize("key, base_changes, other", STRUCTURAL_CHANGES, ids=[c[0] for c in STRUCTURAL_CHANGES])
def test_structural_keys_are_refused(key, base_changes, other):
    assert key in STRUCTURAL_KEYS
    base = _base(base_changes)
    with pytest.raises(ParameterError, match="structure"):
        mrcontrol.simulate_batch([base, base.updated({key: other})])


# Optional keys: a member that leaves the key unset (None: no limit, R from the sensor, the default P0)
# batched with members that set it. The 3x3-matrix form of the initial covariance is exercised too.
OPTIONAL_MIXES = {
    "actuator.u_max": ({}, [U_MAX, None, U_MAX * 0.8]),
    "filter.measurement_variance": (KALMAN, [R_UNIFORM * 0.8, None, R_UNIFORM * 1.25]),
    "filter.initial_covariance": (KALMAN, [[0.5 * R_UNIFORM, 2e-4, 50.0], None,   # None: diag(R, 1e-4, 1e2)
                                           [[2 * R_UNIFORM, 0.0, 0.0], [0.0, 1e-3, 1e-3], [0.0, 1e-3, 10.0]]]),
    "filter.input_gain": (OBSERVER, [800.0, None, 1250.0]),                          # None: 1/Gbar
}
OPTIONAL_MEMBER_KEYS = [k for k in OPTIONAL_KEYS if k in MEMBER_KEYS]


def test_optional_mixes_cover_the_optional_member_keys():
    assert sorted(OPTIONAL_MIXES) == sorted(OPTIONAL_MEMBER_KEYS)


@pytest.mark.parametrize("key", OPTIONAL_MEMBER_KEYS, ids=OPTIONAL_MEMBER_KEYS)
def test_optional_key_unset_in_one_member(key):
    base_changes, values = OPTIONAL_MIXES[key]
    base = _base(base_changes)
    assert base.value(key) is None
    _check_members([base.updated({key: v}) for v in values], values, f"{key} in base {base_changes}")


# Per-axis gains (Controller.PER_AXIS, generated): in 2-D, a member with one number batched with members
# that give one value per axis.
PER_AXIS = list(mrcontrol.Controller.PER_AXIS)


@pytest.mark.parametrize("name", PER_AXIS, ids=[f"controller.{n}" for n in PER_AXIS])
def test_per_axis_gain_members(name):
    key = f"controller.{name}"
    assert key in MEMBER_KEYS
    base = _base({"trajectory.preset": "thesis-2d", **SATURATING, **DISTURBED})
    d = base.value(key)
    if d == 0:                       # Kaw: a default of 0 does not scale
        values = [0.0, [1.0, 2.0], [2.0, 1.0]]   # z differs in each pair: the x value of K_aw does not change this run
    else:
        lo, hi = (d * 0.8, d * 1.25)
        assert name != "gamma" or hi < 1
        values = [d, [lo, hi], [hi, d]]
    _check_members([base.updated({key: v}) for v in values], values, f"{key} per axis in 2-D")
