"""The scenario tree: thesis defaults, TOML loading, validation messages, dotted updates, round trip."""

import numpy as np
import pytest

import mrcontrol as mc
from mrcontrol.blocks.trajectory import Segment, Trajectory, trajectory_preset
from mrcontrol.errors import ParameterError, ScenarioFileError, UnknownKeyError
from mrcontrol.scenario import AXES, Scenario, Simulation, load_scenario, scenario_from_dict

SQ = np.sqrt(0.5)


def test_defaults_are_table_3_1_with_errata():
    s = Scenario()
    assert (s.simulation.duration, s.simulation.sample_time, s.simulation.seed) == (5.0, 0.002, 0)
    assert s.simulation.n_steps == 2500
    np.testing.assert_allclose(s.simulation.times[[0, 1, -1]], [0.0, 0.002, 5.0])
    assert s.simulation.substeps == mc.DEFAULT_SUBSTEPS
    assert (s.bead.radius, s.bead.density, s.bead.magnetization) == (300e-6, 8000.0, 1.95e6)
    assert (s.blood.viscosity, s.blood.density, s.blood.drag_scale) == (5e-3, 1060.0, 1.0)
    # reading 1: 0.045 + 0.055 sin 2πt, down
    assert (s.flow.mean, s.flow.amplitude, s.flow.frequency, s.flow.function) == (0.045, 0.055, 1.0, None)
    np.testing.assert_array_equal(s.flow_direction, [-1.0])
    assert s.trajectory == trajectory_preset("thesis-1d")
    c = s.controller                      # Fig. 3-5b
    assert (c.law, c.Gbar, c.Kd, c.Kp, c.Ktsm, c.gamma, c.lam) == ("tdc-tsm", 0.001, 20.0, 100.0, 120.0,
                                                                   0.6, 50.0)
    assert (c.Kaw, c.tdc_antiwindup, c.acceleration_estimate) == (0.0, False, "delayed")
    assert s.actuator.u_max is None and s.actuator.limit == "per-axis"   # reported runs: no saturation
    assert (s.disturbance.force, s.disturbance.start) == (0.0, 1.0)
    assert s.sensor.noise == "none"
    assert s.axes == ("z",) and s.n_axes == 1
    np.testing.assert_array_equal(s.up, [1.0])


FULL_TOML = """
[simulation]
duration = 2.0
sample_time = 0.001
seed = 42
axes = ["z"]
substeps = 4

[bead]
radius = 250e-6
density = 7500.0
magnetization = 1.5e6

[blood]
viscosity = 6e-3
density = 1050
drag_scale = 1.2

[blood.flow]
mean = 0.03
amplitude = 0.02
frequency = 1.25

[trajectory]
start = [0.001]

[[trajectory.segments]]
to = [0.005]
duration = 1.0

[[trajectory.segments]]
to = [0.004]
duration = 0.5

[controller]
law = "tdc"
Gbar = 0.003
Kd = 10.0
Kp = 25.0
Ktsm = 0.0
gamma = 0.7
lam = 20.0
Kaw = 1.5
tdc_antiwindup = true
acceleration_estimate = "central"

[actuator]
u_max = 0.07
limit = "norm"

[disturbance]
force = -2.5e-6
start = 1.0

[sensor]
noise = "uniform"
amplitude = 1e-4
"""


def test_load_toml_with_every_section(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(FULL_TOML)
    s = load_scenario(path)
    assert s.simulation == Simulation(duration=2.0, sample_time=0.001, seed=42, axes=("z",), substeps=4)
    assert (s.bead.radius, s.bead.density, s.bead.magnetization) == (250e-6, 7500.0, 1.5e6)
    assert (s.blood.viscosity, s.blood.density, s.blood.drag_scale) == (6e-3, 1050.0, 1.2)
    assert isinstance(s.blood.density, float)
    assert (s.flow.mean, s.flow.amplitude, s.flow.frequency) == (0.03, 0.02, 1.25)
    assert s.trajectory == Trajectory((0.001,), (Segment((0.005,), 1.0), Segment((0.004,), 0.5)))
    assert s.trajectory.boundaries.tolist() == [0.0, 1.0, 1.5]
    c = s.controller
    assert (c.law, c.Gbar, c.Kd, c.Kp, c.Ktsm, c.gamma, c.lam, c.Kaw, c.tdc_antiwindup,
            c.acceleration_estimate) == ("tdc", 0.003, 10.0, 25.0, 0.0, 0.7, 20.0, 1.5, True, "central")
    assert (s.actuator.u_max, s.actuator.limit) == (0.07, "norm")
    assert (s.disturbance.force, s.disturbance.start) == (-2.5e-6, 1.0)
    assert (s.sensor.noise, s.sensor.amplitude) == ("uniform", 1e-4)
    # Loading a string path works the same way.
    assert load_scenario(str(path)) == s


def test_load_preset_toml(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('[trajectory]\npreset = "thesis-2d"\n[simulation]\nduration = 1.5\n')
    s = load_scenario(path)
    assert s.trajectory == trajectory_preset("thesis-2d")
    assert s.axes == ("x", "z")


def test_empty_file_is_the_default_scenario(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("")
    assert load_scenario(path) == Scenario()
    assert scenario_from_dict({}) == Scenario()


BAD = [
    # (data, exception, pattern): the message names the key, the value and what is allowed
    ({"controler": {"Gbar": 0.001}}, UnknownKeyError,
     r"unknown section \[controler\]: allowed sections are simulation, bead, blood, trajectory, controller"),
    ({"flow": {"mean": 0.0}}, UnknownKeyError, r"unknown section \[flow\]"),
    ({"controller": {"Gbar": 0.001, "gama": 0.5}}, UnknownKeyError,
     r"unknown key controller\.gama: allowed keys are law, Gbar, Kd, Kp, Ktsm, gamma"),
    ({"blood": {"flow": {"amp": 0.1}}}, UnknownKeyError,
     r"unknown key blood\.flow\.amp: allowed keys are mean, amplitude, frequency$"),
    ({"blood": {"flow": {"function": "sin"}}}, UnknownKeyError, r"unknown key blood\.flow\.function"),
    ({"trajectory": {"segments": [{"to": [0.01], "time": 1.0}]}}, UnknownKeyError,
     r"unknown key trajectory\.segments\[0\]\.time: allowed keys are to, duration"),
    ({"bead": {"radius": -3e-4}}, ParameterError, r"bead\.radius = -0\.0003: must be >= 1e-07"),
    ({"bead": {"radius": 0}}, ParameterError, r"bead\.radius = 0\.0: must be >= 1e-07"),
    ({"bead": {"radius": 2.0}}, ParameterError,
     r"bead\.radius = 2\.0: must be smaller than vessel\.radius = 0\.001"),        # the 1 mm vessel
    ({"bead": {"density": 0.0}}, ParameterError, r"bead\.density = 0\.0: must be >= 0\.001 and <= 100000"),
    ({"bead": {"density": -8000.0}}, ParameterError, r"bead\.density = -8000\.0: must be >= 0\.001 and <= 100000"),
    ({"blood": {"density": 0.0}}, ParameterError, r"blood\.density = 0\.0: must be >= 0\.001 and <= 100000"),
    ({"blood": {"viscosity": -5e-3}}, ParameterError, r"blood\.viscosity = -0\.005: must be >= 1e-06 and <= 1e\+06"),
    ({"blood": {"viscosity": 0.0}}, ParameterError, r"blood\.viscosity = 0\.0: must be >= 1e-06 and <= 1e\+06"),
    ({"simulation": {"sample_time": 0.0}}, ParameterError,
     r"simulation\.sample_time = 0\.0: must be >= 1e-06 and <= 1"),
    ({"simulation": {"sample_time": -0.002}}, ParameterError,
     r"simulation\.sample_time = -0\.002: must be >= 1e-06"),
    ({"controller": {"gamma": 1.0}}, ParameterError, r"controller\.gamma = 1\.0: must be > 0 and < 1"),
    ({"controller": {"gamma": 0.0}}, ParameterError, r"controller\.gamma = 0\.0: must be > 0 and < 1"),
    ({"simulation": {"duration": 1.0005}}, ParameterError,
     r"simulation\.duration = 1\.0005: must be a whole number of sample times \(0\.002 s\); 500\.25 periods"),
    ({"simulation": {"duration": 0.003}}, ParameterError,
     r"simulation\.duration = 0\.003: must be a whole number of sample times"),
    ({"simulation": {"duration": 0.0}}, ParameterError, r"simulation\.duration = 0\.0: must be > 0"),
    ({"simulation": {"seed": -1}}, ParameterError, r"simulation\.seed = -1: must be >= 0"),
    ({"simulation": {"seed": 1.5}}, ParameterError, r"simulation\.seed = 1\.5: must be an integer"),
    ({"simulation": {"substeps": 0}}, ParameterError, r"simulation\.substeps = 0: must be >= 1"),
    ({"simulation": {"axes": ["z", "x"]}, "trajectory": {"preset": "thesis-2d"}}, ParameterError,
     r"simulation\.axes = \['z', 'x'\]: must list distinct axes in the order x, y, z"),
    ({"simulation": {"axes": ["w"]}}, ParameterError,
     r"simulation\.axes = 'w': must be one of 'x' \| 'y' \| 'z'"),
    ({"simulation": {"axes": "z"}}, ParameterError,
     r"simulation\.axes = 'z': must be a non-empty list of 'x', 'y', 'z'"),
    ({"simulation": {"axes": ["x", "z"]}}, ParameterError,
     r"simulation\.axes = \['x', 'z'\]: must have one axis per trajectory coordinate \(1\)"),
    ({"simulation": {"axes": ["z"]}, "trajectory": {"preset": "thesis-2d"}}, ParameterError,
     r"simulation\.axes = \['z'\]: must have one axis per trajectory coordinate \(2\)"),
    ({"trajectory": {"preset": "thesis-9d"}}, ParameterError,
     r"trajectory\.preset = 'thesis-9d': must be one of 'thesis-1d' \| 'thesis-2d'"),
    ({"trajectory": {"preset": "thesis-1d", "start": [0.0]}}, ParameterError,
     r"trajectory\.preset: give either a preset or start and segments, not both"),
    ({"trajectory": {"segments": [{"to": [0.01]}]}}, ParameterError,
     r"trajectory\.segments\[0\]: needs both 'to' and 'duration'"),
    ({"trajectory": {"start": [0, 0, 0, 0], "segments": [{"to": [0, 0, 0, 0], "duration": 1.0}]}}, ParameterError,
     r"trajectory\.start = \[0\.0, 0\.0, 0\.0, 0\.0\]: must have 1 to 3 values"),
    ({"actuator": {"u_max": 0.0}}, ParameterError, r"actuator\.u_max = 0\.0: must be > 0"),
    ({"actuator": {"u_max": -0.07}}, ParameterError, r"actuator\.u_max = -0\.07: must be > 0"),
    ({"sensor": {"noise": "pink"}}, ParameterError, r"sensor\.noise = 'pink': must be one of"),
    ({"controller": 0.001}, ParameterError, r"\[controller\] = 0\.001: must be a table"),
]


@pytest.mark.parametrize("data, exc, pattern", BAD)
def test_bad_scenario_rejected(data, exc, pattern):
    with pytest.raises(exc, match=pattern):
        scenario_from_dict(data)


def test_unknown_key_error_is_a_parameter_error_and_a_value_error():
    with pytest.raises(ValueError):
        scenario_from_dict({"controler": {}})
    assert issubclass(UnknownKeyError, ParameterError)
    assert issubclass(ScenarioFileError, ValueError)


def test_bad_value_in_a_toml_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[controller]\ngamma = 1.2\n")
    with pytest.raises(ParameterError, match=r"controller\.gamma = 1\.2: must be > 0 and < 1"):
        load_scenario(path)
    path.write_text("[controler]\nGbar = 0.001\n")
    with pytest.raises(UnknownKeyError, match=r"unknown section \[controler\]"):
        load_scenario(path)


def test_malformed_toml_is_a_scenario_file_error(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[controller\nGbar = 0.001\n")
    with pytest.raises(ScenarioFileError, match=r"scenario file '.*broken\.toml' is not valid TOML"):
        load_scenario(path)
    path.write_text("[controller]\nGbar = \n")
    with pytest.raises(ScenarioFileError, match=r"is not valid TOML"):
        load_scenario(path)


def test_missing_file_is_a_scenario_file_error(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(ScenarioFileError, match=r"cannot read scenario file '.*nope\.toml': No such file"):
        load_scenario(path)


@pytest.mark.parametrize("changes, check", [
    ({"controller.Gbar": 0.003}, lambda s: s.controller.Gbar == 0.003),
    ({"blood.flow.mean": 0.0}, lambda s: s.flow.mean == 0.0 and s.flow.amplitude == 0.055),
    ({"blood.flow.amplitude": 0.0}, lambda s: s.flow(0.25) == 0.045),
    ({"blood.viscosity": 6e-3}, lambda s: s.blood.viscosity == 6e-3),
    ({"actuator.u_max": 0.07}, lambda s: s.actuator.u_max == 0.07),
    ({"actuator.u_max": 0.07, "actuator.limit": "norm"},
     lambda s: (s.actuator.u_max, s.actuator.limit) == (0.07, "norm")),
    ({"disturbance.force": -2.5e-6}, lambda s: s.disturbance.force == -2.5e-6),
    ({"simulation.substeps": 8, "simulation.duration": 1.0},
     lambda s: (s.simulation.substeps, s.simulation.n_steps) == (8, 500)),
    ({"trajectory.preset": "thesis-1d"}, lambda s: s.trajectory == trajectory_preset("thesis-1d")),
    ({"sensor.noise": "uniform", "simulation.seed": 3},
     lambda s: (s.sensor.noise, s.simulation.seed) == ("uniform", 3)),
])
def test_updated_with_dotted_keys(changes, check):
    base = Scenario()
    s = base.updated(changes)
    assert check(s)
    assert base == Scenario()                 # the original is untouched


def test_updated_preset_changes_the_axes():
    # The 2-D preset on a default scenario: the axes follow the new trajectory, like a TOML file with
    # the same content (test_load_preset_toml).
    s = Scenario().updated({"trajectory.preset": "thesis-2d", "simulation.duration": 1.5})
    assert s.trajectory == trajectory_preset("thesis-2d")
    assert s.axes == ("x", "z")


def test_updated_preset_with_explicit_axes():
    s = Scenario().updated({"trajectory.preset": "thesis-2d", "simulation.axes": ["x", "z"]})
    assert s.axes == ("x", "z") and s.trajectory.n_axes == 2


def test_updated_values_are_validated():
    with pytest.raises(ParameterError, match=r"controller\.gamma = 1\.5: must be > 0 and < 1"):
        Scenario().updated({"controller.gamma": 1.5})
    with pytest.raises(ParameterError, match=r"actuator\.u_max = 0\.0: must be > 0"):
        Scenario().updated({"actuator.u_max": 0.0})


@pytest.mark.parametrize("key", [
    "controller.Gbarr", "controler.Gbar", "blood.flow.meen", "blood.flw.mean", "actuator.umax",
    "trajectory.presets", "simulation.duration.x", "Gbar",
])
def test_updated_rejects_unknown_dotted_keys(key):
    with pytest.raises(UnknownKeyError, match=rf"unknown scenario key '{key}'"):
        Scenario().updated({key: 1.0})


def test_to_dict_round_trip_gives_an_equal_scenario():
    s = Scenario()
    assert scenario_from_dict(s.to_dict()) == s


def test_to_dict_round_trip_of_a_non_default_scenario(tmp_path):
    path = tmp_path / "run.toml"
    path.write_text(FULL_TOML)
    s = load_scenario(path)                    # explicit axes, so unaffected by axis defaulting
    d = s.to_dict()
    assert d["actuator"] == {"u_max": 0.07, "limit": "norm"}
    assert d["blood"]["flow"] == {"mean": 0.03, "amplitude": 0.02, "frequency": 1.25}
    assert d["trajectory"]["segments"][1] == {"to": [0.004], "duration": 0.5}
    assert scenario_from_dict(d) == s


def test_to_dict_has_the_toml_shape():
    d = Scenario().to_dict()
    assert set(d) == {"simulation", "bead", "blood", "trajectory", "controller", "actuator",
                      "disturbance", "sensor", "filter", "vessel"}
    assert "u_max" not in d["actuator"]                # None is not representable in TOML
    assert d["controller"]["Ktsm"] == 120.0


@pytest.mark.parametrize("preset, axes", [("thesis-1d", ("z",)), ("thesis-2d", ("x", "z"))])
def test_axes_default_from_the_trajectory_dimension(preset, axes):
    s = scenario_from_dict({"trajectory": {"preset": preset}})
    assert s.simulation.axes is None
    assert s.axes == axes
    np.testing.assert_array_equal(s.up, [a == "z" for a in axes])


def test_3d_axes_default():
    # A straight 3-D path brings its vessel: the default direction is along it, pointing up.
    s = Scenario(trajectory=Trajectory((0.0, 0.0, 0.0), (Segment((0.01, 0.0, 0.01), 1.0),)))
    assert s.axes == AXES
    np.testing.assert_array_equal(s.up, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(s.flow_direction, [-SQ, 0.0, -SQ], rtol=1e-15)


@pytest.mark.parametrize("axes", [("x",), ("y",)])
def test_a_1d_model_off_z_is_refused(axes):
    # Gravity acts along z: a 1-D model along x would drop it without a word.
    with pytest.raises(ParameterError, match=r"simulation\.axes = \['[xy]'\]: a 1-D model runs along a vertical "
                                             r"vessel, on z, where gravity acts; .* \['x', 'z'\]"):
        Scenario(simulation=Simulation(axes=axes))


@pytest.mark.parametrize("axes, traj", [
    (("x", "z"), Trajectory()),
    (("z",), trajectory_preset("thesis-2d")),
    (("x", "y", "z"), trajectory_preset("thesis-2d")),
])
def test_mismatched_axes_rejected(axes, traj):
    with pytest.raises(ParameterError, match=r"simulation\.axes = .*: must have one axis per trajectory "
                                             rf"coordinate \({traj.n_axes}\)"):
        Scenario(simulation=Simulation(axes=axes), trajectory=traj)


def test_scenario_section_types_checked():
    with pytest.raises(ParameterError, match=r"Scenario\.controller = 3: must be a Controller"):
        Scenario(controller=3)


# --------------------------------------------------------------------------------------------------
# The [filter] section
# --------------------------------------------------------------------------------------------------

FILTER_TOML = """
[sensor]
noise = "uniform"
amplitude = 1e-4

[filter]
placement = "kalman"
time_constant = 0.005
measurement_variance = 4e-9
process_noise = 2e4
initial_covariance = [[4e-9, 0.0, 0.0], [0.0, 1e-3, 1e-4], [0.0, 1e-4, 50.0]]
"""


def test_filter_section_defaults():
    f = Scenario().filter
    assert f == mc.Filter()
    assert (f.placement, f.time_constant, f.measurement_variance, f.process_noise, f.initial_covariance) == \
        ("none", 0.01, None, 3e5, None)
    assert scenario_from_dict({"filter": {}}) == Scenario()


def test_load_toml_with_a_filter_section(tmp_path):
    path = tmp_path / "kf.toml"
    path.write_text(FILTER_TOML)
    f = load_scenario(path).filter
    assert (f.placement, f.time_constant, f.measurement_variance, f.process_noise) == \
        ("kalman", 0.005, 4e-9, 2e4)
    assert f.initial_covariance == ((4e-9, 0.0, 0.0), (0.0, 1e-3, 1e-4), (0.0, 1e-4, 50.0))
    assert isinstance(f.process_noise, float)


@pytest.mark.parametrize("table, field, value", [
    ({"placement": "feedback"}, "placement", "feedback"),
    ({"placement": "command", "time_constant": 0.1}, "time_constant", 0.1),
    ({"time_constant": 1}, "time_constant", 1.0),                      # an integer becomes a float
    ({"placement": "kalman", "initial_covariance": [1e-8, 1e-4, 1e2]}, "initial_covariance",
     ((1e-8, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 1e2))),        # 3 variances: the diagonal
    ({"measurement_variance": 1e-9}, "measurement_variance", 1e-9),
])
def test_filter_section_values(table, field, value):
    got = getattr(scenario_from_dict({"filter": table}).filter, field)
    assert got == value and type(got) is type(value)


def test_filter_round_trip_through_to_dict(tmp_path):
    path = tmp_path / "kf.toml"
    path.write_text(FILTER_TOML)
    s = load_scenario(path)
    d = s.to_dict()
    assert d["filter"]["placement"] == "kalman"
    assert np.array_equal(d["filter"]["initial_covariance"], [[4e-9, 0, 0], [0, 1e-3, 1e-4], [0, 1e-4, 50.0]])
    assert scenario_from_dict(d) == s
    # Unset optional values are left out (TOML has no null).
    d0 = Scenario().to_dict()["filter"]
    assert d0 == {"placement": "none", "time_constant": 0.01, "process_noise": 3e5, "prior": "none"}


@pytest.mark.parametrize("changes, check", [
    ({"filter.placement": "kalman"}, lambda f: f.placement == "kalman"),
    ({"filter.time_constant": 0.05}, lambda f: f.time_constant == 0.05),
    ({"filter.measurement_variance": 2e-9}, lambda f: f.measurement_variance == 2e-9),   # absent from to_dict
    ({"filter.initial_covariance": [1.0, 2.0, 3.0]}, lambda f: f.initial_covariance[2] == (0.0, 0.0, 3.0)),
    ({"filter.process_noise": 10.0}, lambda f: f.process_noise == 10.0),
])
def test_updated_filter_keys(changes, check):
    assert check(Scenario().updated(changes).filter)


BAD_FILTER = [
    ({"filter": {"placement": "kalmann"}}, ParameterError,
     r"filter\.placement = 'kalmann': must be one of 'none' \| 'feedback' \| 'command' \| 'velocity' \| "
     r"'acceleration' \| 'kalman'"),
    ({"filter": {"placement": "location2"}}, ParameterError, r"filter\.placement = 'location2': must be one of"),
    ({"filter": {"time_constant": 0.0}}, ParameterError, r"filter\.time_constant = 0\.0: must be > 0"),
    ({"filter": {"time_constant": -0.01}}, ParameterError, r"filter\.time_constant = -0\.01: must be > 0"),
    ({"filter": {"measurement_variance": 0.0}}, ParameterError,
     r"filter\.measurement_variance = 0\.0: must be > 0"),
    ({"filter": {"process_noise": -1.0}}, ParameterError, r"filter\.process_noise = -1\.0: must be > 0"),
    ({"filter": {"initial_covariance": [1, -1, 1]}}, ParameterError,
     r"filter\.initial_covariance = \[1, -1, 1\]: must be symmetric positive definite"),
    ({"filter": {"initial_covariance": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}}, ParameterError,
     r"filter\.initial_covariance = .*: must be symmetric positive definite"),
    ({"filter": {"initial_covariance": [1, 1, 1, 1]}}, ParameterError,
     r"filter\.initial_covariance = \[1, 1, 1, 1\]: must be 3 variances or a 3x3 matrix"),
    ({"filter": {"tau": 0.01}}, UnknownKeyError,
     r"unknown key filter\.tau: allowed keys are placement, time_constant, measurement_variance, "
     r"process_noise, initial_covariance, input_gain, prior$"),
    ({"filter": 0.01}, ParameterError, r"\[filter\] = 0\.01: must be a table"),
    ({"filters": {"placement": "kalman"}}, UnknownKeyError, r"unknown section \[filters\]"),
]


@pytest.mark.parametrize("data, exc, pattern", BAD_FILTER)
def test_bad_filter_section_rejected(data, exc, pattern):
    with pytest.raises(exc, match=pattern):
        scenario_from_dict(data)


def test_bad_filter_value_in_a_toml_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[filter]\nplacement = "kalmann"\n')
    with pytest.raises(ParameterError, match=r"filter\.placement = 'kalmann': must be one of"):
        load_scenario(path)
    path.write_text("[filter]\ninitial_covariance = [[1, 2, 0], [2, 1, 0], [0, 0, 1]]\n")
    with pytest.raises(ParameterError, match=r"filter\.initial_covariance = .*: must be symmetric positive"):
        load_scenario(path)


@pytest.mark.parametrize("key", ["filter.tau", "filter.placement.x", "filters.placement"])
def test_updated_rejects_unknown_filter_keys(key):
    with pytest.raises(UnknownKeyError, match=rf"unknown scenario key '{key}'"):
        Scenario().updated({key: 1.0})
