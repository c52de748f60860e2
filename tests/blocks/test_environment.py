"""Blood flow (Table 3-1, reading 1) and the disturbance step (reading 10): functions and source blocks."""


import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrcontrol.blocks.environment import (
    Disturbance,
    FlowProfile,
    disturbance_force,
    disturbance_source,
    flow_source,
    flow_speed,
)
from mrcontrol.errors import ParameterError
from mrcontrol.scenario import Scenario, scenario_from_dict


@pytest.mark.parametrize("t, expected", [
    (0.0, 0.045),              # mean
    (0.25, 0.100),             # peak 45 + 55 = 100 mm/s (§1.4)
    (0.5, 0.045),
    (0.75, -0.010),            # trough 45 - 55 = -10 mm/s
    (1.25, 0.100),             # 1 Hz period
    (1.0 / 12.0, 0.045 + 0.055 * 0.5),   # sin(π/6) = 1/2
])
def test_default_flow_speed_is_errata_1(t, expected):
    assert FlowProfile()(t) == pytest.approx(expected, abs=1e-15)
    assert flow_speed(t, 0.045, 0.055, 1.0) == pytest.approx(expected, abs=1e-15)


def test_default_profile_fields():
    f = FlowProfile()
    assert (f.mean, f.amplitude, f.frequency, f.function) == (0.045, 0.055, 1.0, None)


def test_flow_source_points_down_for_a_z_only_model():
    sc = Scenario()
    assert sc.axes == ("z",)
    np.testing.assert_array_equal(sc.flow_direction, [-1.0])
    blk = flow_source(sc.flow, sc.flow_direction)
    assert blk.dt is None and blk.ninputs == 0 and blk.nstates == 0
    assert blk.output_labels == ["v_f[0]"]
    assert blk.output(0.25, [], [])[0] == pytest.approx(-0.1, abs=1e-15)
    assert blk.output(0.75, [], [])[0] == pytest.approx(0.010, abs=1e-15)


def test_flow_source_2d_normalises_the_direction():
    blk = flow_source(FlowProfile(), [3.0, -4.0])
    out = blk.output(0.25, [], [])
    np.testing.assert_allclose(out, [0.1 * 0.6, -0.1 * 0.8], rtol=1e-14)
    assert blk.output_labels == ["v_f[0]", "v_f[1]"]


def test_flow_of_the_2d_scenario_runs_down_its_45_degree_vessel():
    sc = scenario_from_dict({"trajectory": {"preset": "thesis-2d"}, "simulation": {"duration": 1.5}})
    assert sc.axes == ("x", "z")
    sq = np.sqrt(0.5)
    np.testing.assert_allclose(sc.flow_direction, [-sq, -sq], rtol=1e-15)
    np.testing.assert_allclose(flow_source(sc.flow, sc.flow_direction).output(0.25, [], []),
                               [-0.1 * sq, -0.1 * sq], rtol=1e-14)


@pytest.mark.parametrize("direction", [[0.0], [0.0, 0.0], [[1.0]], [np.nan]])
def test_flow_source_rejects_bad_direction(direction):
    with pytest.raises(ParameterError, match=r"flow direction = .*: must be a non-zero vector"):
        flow_source(FlowProfile(), direction)


@given(t=st.floats(0, 10), mean=st.floats(-0.2, 0.2))
def test_constant_profile_has_zero_amplitude(t, mean):
    assert FlowProfile(mean=mean, amplitude=0.0)(t) == mean


def test_user_callable_replaces_the_sine():
    prof = FlowProfile(function=lambda t: 0.02 + 0.01 * t)
    assert prof(0.0) == pytest.approx(0.02)
    assert prof(2.0) == pytest.approx(0.04)
    # mean/amplitude are ignored when a function is given
    assert FlowProfile(mean=9.0, amplitude=9.0, function=lambda t: 0.03)(0.25) == pytest.approx(0.03)
    blk = flow_source(prof, [-1.0])
    assert blk.output(1.0, [], [])[0] == pytest.approx(-0.03)


def test_frequency_sets_the_period():
    prof = FlowProfile(frequency=2.0)
    assert prof(0.125) == pytest.approx(0.1, abs=1e-15)
    assert prof(0.25) == pytest.approx(0.045, abs=1e-15)
    assert FlowProfile(frequency=0.0)(0.3) == pytest.approx(0.045)


def test_flow_speed_broadcasts_over_batched_parameters():
    mean = np.array([0.0, 0.045, 0.1])
    amp = np.array([0.01, 0.055, 0.0])
    out = flow_speed(0.25, mean, amp, 1.0)
    np.testing.assert_allclose(out, [0.01, 0.1, 0.1], atol=1e-15)


@pytest.mark.parametrize("t, expected", [
    (0.0, 0.0), (0.999, 0.0), (1.0, -2.5e-6), (1.0 - 1e-13, -2.5e-6), (1.5, -2.5e-6), (5.0, -2.5e-6),
])
def test_disturbance_step_before_and_after_start(t, expected):
    d = Disturbance(force=-2.5e-6, start=1.0)
    assert float(disturbance_force(t, d.force, d.start)) == expected
    blk = disturbance_source(d, [1.0])
    assert blk.dt is None and blk.output_labels == ["d[0]"]
    assert blk.output(t, [], [])[0] == expected


def test_disturbance_acts_along_z_only():
    blk = disturbance_source(Disturbance(force=-2.5e-6, start=0.5), [0.0, 1.0])
    np.testing.assert_array_equal(blk.output(0.4, [], []), [0.0, 0.0])
    np.testing.assert_array_equal(blk.output(0.6, [], []), [0.0, -2.5e-6])
    blk_x = disturbance_source(Disturbance(force=-2.5e-6, start=0.5), [0.0])
    np.testing.assert_array_equal(blk_x.output(0.6, [], []), [0.0])


def test_default_disturbance_is_off():
    d = Disturbance()
    assert (d.force, d.start) == (0.0, 1.0)
    assert float(disturbance_force(3.0, d.force, d.start)) == 0.0


def test_disturbance_force_broadcasts():
    out = disturbance_force(np.array([0.5, 1.5]), -2.5e-6, 1.0)
    np.testing.assert_array_equal(out, [0.0, -2.5e-6])


@pytest.mark.parametrize("build, pattern", [
    (lambda: FlowProfile(amplitude=-0.01), r"blood\.flow\.amplitude = -0\.01: must be >= 0"),
    (lambda: FlowProfile(frequency=-1.0), r"blood\.flow\.frequency = -1\.0: must be >= 0"),
    (lambda: FlowProfile(mean=float("nan")), r"blood\.flow\.mean = nan: must be finite"),
    (lambda: FlowProfile(function=0.05), r"blood\.flow\.function = 0\.05: must be callable or None"),
    (lambda: FlowProfile(function="sin"), r"blood\.flow\.function = 'sin': must be callable or None"),
    (lambda: Disturbance(start=-1.0), r"disturbance\.start = -1\.0: must be >= 0"),
    (lambda: Disturbance(force="big"), r"disturbance\.force = 'big': must be a real number"),
])
def test_bad_environment_values_rejected(build, pattern):
    with pytest.raises(ParameterError, match=pattern):
        build()
