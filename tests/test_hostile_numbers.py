"""Numbers that overflow, mean nothing, or drop meaning silently (issue 21).

Every case here failed before its fix: an ``OverflowError``, ``ZeroDivisionError`` or ``ValueError``
traceback, a NaN reported as a divergence, or a run that dropped gravity or the vessel without a word. Each
bound is tested at the limit (accepted) and one ulp past it (refused, the message naming the field, the
value and the range).
"""

import math
import re
import warnings

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol import limits
from mrcontrol.blocks.environment import FlowProfile
from mrcontrol.cli import main
from mrcontrol.closed_loop import build_loop, initial_state
from mrcontrol.errors import ParameterError
from mrcontrol.single_run import scenario_metrics

SHORT = {"simulation.duration": 0.02}
UP = math.inf
M = 1.7976931348623157e308                    # the largest float


def _past(x, toward=UP):
    return math.nextafter(x, toward)


def _seg(to, duration=1.0):
    return [{"to": to, "duration": duration}]


def _path1(start=0.0, to=0.01, duration=1.0):
    return {"trajectory.start": [start], "trajectory.segments": _seg([to], duration)}


#: A vertical 2-D path at x = 1 m (the largest coordinate) with its vessel along it.
def _path2(x=1.0, point=None):
    ch = {"trajectory.start": [1.0, 0.0], "trajectory.segments": _seg([1.0, 0.005]), "vessel.direction": [0.0, 1.0]}
    return {**ch, "vessel.point": [x, 0.0] if point is None else point}


def _refused(changes, pattern):
    with pytest.raises(ParameterError, match=pattern) as info:
        mr.Scenario().updated({**SHORT, **changes})
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------------------------------------------
# The reported defects and their kin: refused in one line naming the field, the value and the range
# ---------------------------------------------------------------------------------------------------

REFUSED = [
    # 1. a segment duration whose quintic 1/T⁵ overflows (was OverflowError) or underflows (was NaN)
    (_path1(duration=1e300), r"^trajectory\.segments\[0\]\.duration = 1e\+300: must be >= 1e-06 and <= 1e\+06$"),
    (_path1(duration=1e-300), r"^trajectory\.segments\[0\]\.duration = 1e-300: must be >= 1e-06"),
    (_path1(duration=5e-324), r"^trajectory\.segments\[0\]\.duration = 5e-324: must be >= 1e-06"),
    (_path1(duration=2**63), r"^trajectory\.segments\[0\]\.duration = 9\.223372036854776e\+18: must be"),
    # 2. a noise amplitude whose square overflows in the Kalman R (was OverflowError), or numpy's width
    ({"sensor.noise": "uniform", "sensor.amplitude": 1e300, "filter.placement": "kalman"},
     r"^sensor\.amplitude = 1e\+300: must be >= 0 and <= 1$"),
    ({"sensor.noise": "gaussian", "sensor.amplitude": 1e300, "filter.placement": "observer"},
     r"^sensor\.amplitude = 1e\+300: must be >= 0 and <= 1$"),
    ({"sensor.noise": "uniform", "sensor.amplitude": M}, r"^sensor\.amplitude = 1\.7976931348623157e\+308: must be"),
    # 3. positions so far out that p_d - p is 0 (was: peak |e| 0.0 mm, no wall contact, no divergence)
    ({"trajectory.start": [1e300], "trajectory.segments": _seg([1e300])},
     r"^trajectory\.segments\[0\]\.to\[0\] = 1e\+300: must be >= -1 and <= 1$"),
    (_path1(start=1e300), r"^trajectory\.start\[0\] = 1e\+300: must be >= -1 and <= 1$"),
    (_path1(start=-1e300), r"^trajectory\.start\[0\] = -1e\+300: must be >= -1 and <= 1$"),
    ({"trajectory.start": [1e300, 1e300], "trajectory.segments": _seg([1e300, 1e300])},
     r"^trajectory\.segments\[0\]\.to\[0\] = 1e\+300: must be >= -1 and <= 1$"),
    ({"trajectory.start": [0.0, 1e300], "trajectory.segments": _seg([0.0, 0.0])},
     r"^trajectory\.start\[1\] = 1e\+300: must be >= -1 and <= 1$"),
    ({"trajectory.preset": "thesis-2d", "vessel.point": [1e300, 1e300]},
     r"^vessel\.point\[0\] = 1e\+300: must be >= -1 and <= 1$"),       # was: "nan mm from the centre line"
    ({"vessel.radius": 1e300}, r"^vessel\.radius = 1e\+300: must be > 0 and <= 1$"),
    # 4. 2-D without z: gravity and the disturbance dropped in silence (as ["x"] alone is refused)
    ({"simulation.axes": ["x", "y"], "trajectory.preset": "thesis-2d"},
     r"^simulation\.axes = \['x', 'y'\]: leaves out z, along which gravity and the disturbance act; .*"
     r"e\.g\. \['x', 'z'\] or \['y', 'z'\], with \[vessel\] direction"),
    ({"simulation.axes": ["z", "x"], "trajectory.preset": "thesis-2d"},
     r"^simulation\.axes = \['z', 'x'\]: must list distinct axes in the order x, y, z \(\['x', 'z'\]\)$"),
    ({"simulation.axes": ["z", "y", "x"], "trajectory.start": [0.0] * 3, "trajectory.segments": _seg([0.0] * 3)},
     r"^simulation\.axes = \['z', 'y', 'x'\]: must list distinct axes in the order x, y, z \(\['x', 'y', 'z'\]\)$"),
    ({"simulation.axes": ["z", "z"], "trajectory.preset": "thesis-2d"},
     r"^simulation\.axes = \['z', 'z'\]: must list distinct axes in the order x, y, z$"),
    ({"simulation.axes": ["y"]}, r"^simulation\.axes = \['y'\]: a 1-D model runs along a vertical vessel"),
    # 5. densities and viscosities whose drag or mass under- or overflows (was ZeroDivisionError, NaN drag)
    ({"bead.density": 5e-324}, r"^bead\.density = 5e-324: must be >= 0\.001 and <= 100000$"),
    ({"bead.density": 1e300}, r"^bead\.density = 1e\+300: must be >= 0\.001 and <= 100000$"),
    ({"blood.density": 5e-324}, r"^blood\.density = 5e-324: must be >= 0\.001 and <= 100000$"),
    ({"blood.viscosity": 5e-324}, r"^blood\.viscosity = 5e-324: must be >= 1e-06 and <= 1e\+06$"),
    ({"blood.viscosity": 1e300}, r"^blood\.viscosity = 1e\+300: must be >= 1e-06 and <= 1e\+06$"),
    # a flow sine at or past the Nyquist frequency aliases (1e300 Hz ran as some other flow)
    ({"blood.flow.frequency": 1e300}, r"^blood\.flow\.frequency = 1e\+300: must be >= 0 and <= 500000$"),
    ({"blood.flow.frequency": 250.0}, r"^blood\.flow\.frequency = 250\.0: must be < 250 Hz, the Nyquist frequency"),
    ({"simulation.sample_time": 0.5, "simulation.duration": 1.0},   # the default 1 Hz sine: 0 at every sample
     r"^blood\.flow\.frequency = 1\.0: must be < 1 Hz, the Nyquist frequency .* of the 0\.5 s period"),
    # the observer's b̄ = 1/Ḡ overflows to inf (was: NaN estimates, peak |e| NaN)
    ({"filter.placement": "observer", "controller.Gbar": 5e-324},
     r"^controller\.Gbar = 5e-324: the observer's b̄ = 1/Gbar overflows; give filter\.input_gain"),
    # integers past the largest float (a TOML 10**400; was OverflowError) and past repr's 4300 digits
    ({"disturbance.force": 10**400}, r"^disturbance\.force = an integer of about 401 digits: must be finite"),
    ({"blood.viscosity": 10**400}, r"^blood\.viscosity = an integer of about 401 digits: must be >= 1e-06"),
    (_path1(start=-10**400), r"^trajectory\.start\[0\] = a negative integer of about 401 digits: must be >= -1"),
    ({"simulation.seed": 10**5000}, r"^simulation\.seed = an integer of about 5001 digits: must be >= 0 and <= 9223"),
    ({"controller.Gbar": 10**5000}, r"^controller\.Gbar = an integer of about 5001 digits: must be > 0$"),
    ({"filter.placement": "kalman", "filter.initial_covariance": [10**400, 1e-4, 1e2]},
     r"^filter\.initial_covariance = \[1000.*: must be 3 variances or a 3x3 matrix$"),
    # bools are not numbers
    ({"trajectory.segments": _seg([True])}, r"^trajectory\.segments\[0\]\.to\[0\] = True: must be a real number$"),
    ({"sensor.amplitude": True}, r"^sensor\.amplitude = True: must be a real number$"),
]


@pytest.mark.parametrize("changes, pattern", REFUSED)
def test_refused_in_one_line(changes, pattern):
    _refused(changes, pattern)


# ---------------------------------------------------------------------------------------------------
# Every bound touched: at the limit accepted, one ulp past it refused
# ---------------------------------------------------------------------------------------------------

NYQUIST = 0.5 / 0.002
#: The smallest Ḡ whose 1/Ḡ is finite.
G_MIN = next(g for g in (1 / M, _past(1 / M), _past(_past(1 / M))) if math.isfinite(1.0 / g))

BOUNDS = [
    # (name, changes at the limit, changes one ulp past it, pattern of the refusal)
    ("start max", _path1(start=1.0, to=1.0), _path1(start=_past(1.0), to=1.0),
     r"trajectory\.start\[0\] = 1\.0000000000000002: must be >= -1 and <= 1"),
    ("start min", _path1(start=-1.0, to=-1.0), _path1(start=_past(-1.0, -UP), to=-1.0),
     r"trajectory\.start\[0\] = -1\.0000000000000002: must be >= -1"),
    ("to max", _path1(to=1.0), _path1(to=_past(1.0)),
     r"trajectory\.segments\[0\]\.to\[0\] = 1\.0000000000000002: must"),
    ("to min", _path1(to=-1.0), _path1(to=_past(-1.0, -UP)),
     r"trajectory\.segments\[0\]\.to\[0\] = -1\.0000000000000002"),
    ("duration min", _path1(duration=1e-6), _path1(duration=_past(1e-6, 0)),
     r"trajectory\.segments\[0\]\.duration = 9\.99999999999\d*e-07: must be >= 1e-06 and <= 1e\+06"),
    ("duration max", _path1(duration=1e6), _path1(duration=_past(1e6)),
     r"trajectory\.segments\[0\]\.duration = 1000000\.0000000001: must be >= 1e-06 and <= 1e\+06"),
    ("vessel.point max", _path2(), _path2(point=[_past(1.0), 0.0]), r"vessel\.point\[0\] = 1\.0000000000000002: must"),
    ("vessel.radius max", {"vessel.radius": 1.0}, {"vessel.radius": _past(1.0)},
     r"vessel\.radius = 1\.0000000000000002: must be > 0 and <= 1"),
    ("sensor.amplitude max", {"sensor.noise": "uniform", "sensor.amplitude": 1.0, "filter.placement": "kalman"},
     {"sensor.noise": "uniform", "sensor.amplitude": _past(1.0), "filter.placement": "kalman"},
     r"sensor\.amplitude = 1\.0000000000000002: must be >= 0 and <= 1"),
    ("sensor.amplitude min", {"sensor.noise": "uniform", "sensor.amplitude": -0.0},
     {"sensor.noise": "uniform", "sensor.amplitude": -5e-324}, r"sensor\.amplitude = -5e-324: must be >= 0"),
    ("bead.density min", {"bead.density": 1e-3}, {"bead.density": _past(1e-3, 0)},
     r"bead\.density = 0\.000999\d*: must be >= 0\.001"),
    ("bead.density max", {"bead.density": 1e5}, {"bead.density": _past(1e5)},
     r"bead\.density = 100000\.00000000001: must"),
    ("blood.density min", {"blood.density": 1e-3}, {"blood.density": _past(1e-3, 0)},
     r"blood\.density = 0\.000999\d*: must"),
    ("blood.density max", {"blood.density": 1e5}, {"blood.density": _past(1e5)},
     r"blood\.density = 100000\.00000000001: must"),
    ("viscosity min", {"blood.viscosity": 1e-6}, {"blood.viscosity": _past(1e-6, 0)},
     r"blood\.viscosity = 9\.99999999999\d*e-07: must be >= 1e-06"),
    ("viscosity max", {"blood.viscosity": 1e6}, {"blood.viscosity": _past(1e6)},
     r"blood\.viscosity = 1000000\.0000000001: must"),
    ("flow Nyquist", {"blood.flow.frequency": _past(NYQUIST, 0)}, {"blood.flow.frequency": NYQUIST},
     r"blood\.flow\.frequency = 250\.0: must be < 250 Hz"),
    ("flow Nyquist, no sine", {"blood.flow.frequency": 1e5, "blood.flow.amplitude": 0.0},
     {"blood.flow.frequency": _past(5e5), "blood.flow.amplitude": 0.0},
     r"blood\.flow\.frequency = 500000\.00000000006: must"),
    ("observer Gbar", {"filter.placement": "observer", "controller.Gbar": G_MIN},
     {"filter.placement": "observer", "controller.Gbar": _past(G_MIN, 0)}, r"controller\.Gbar = .*: the observer's b̄"),
]


@pytest.mark.parametrize("name, at, past, pattern", BOUNDS, ids=[b[0] for b in BOUNDS])
def test_bound_at_the_limit_and_one_ulp_past(name, at, past, pattern):
    mr.Scenario().updated({**SHORT, **at})
    _refused(past, pattern)


@pytest.mark.parametrize("segments, pattern", [
    ([{"to": [0.01], "dur": 1.0}], r"^trajectory\.segments\[0\] = \{'to': \[0\.01\], 'dur': 1\.0\}: must be a Segment"),
    ([5], r"^trajectory\.segments\[0\] = 5: must be a Segment or a table with exactly 'to' and 'duration'$"),
    (5, r"^trajectory\.segments = 5: must be a list of segments$"),
    ([{"to": [0.01], "duration": 1e300}], r"^trajectory\.segments\[0\]\.duration = 1e\+300: must be >= 1e-06"),
])
def test_a_trajectory_built_in_python_names_its_bad_segment(segments, pattern):
    # was: TypeError from Segment(**s), or the OverflowError of the 1e300 s quintic
    with pytest.raises(ParameterError, match=pattern):
        mr.Trajectory((0.0,), segments)


def test_the_absolute_flow_frequency_limit_at_the_dataclass():
    # without a scenario's period (FlowProfile alone, python-control's params) the shortest period's Nyquist
    assert FlowProfile(frequency=limits.MAX_FLOW_FREQUENCY).frequency == 5e5
    with pytest.raises(ParameterError, match=r"frequency = 500000\.00000000006: must be >= 0 and <= 500000"):
        FlowProfile(frequency=_past(limits.MAX_FLOW_FREQUENCY))


# ---------------------------------------------------------------------------------------------------
# Values at the limits run, and are reported correctly
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("changes", [
    {"sensor.noise": "uniform", "sensor.amplitude": 1.0, "filter.placement": "kalman"},
    {"sensor.noise": "gaussian", "sensor.amplitude": 1.0, "filter.placement": "observer"},
    {"sensor.noise": "uniform", "sensor.amplitude": -0.0},             # was: numpy's "high - low < 0"
    {"filter.placement": "kalman", "filter.initial_covariance": [M, 1e-4, 1e2]},   # was: an overflow warning
    {"filter.placement": "observer", "filter.measurement_variance": M},
    {"filter.placement": "kalman", "filter.process_noise": M},
])
def test_extreme_values_run_without_warnings_and_report(changes):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc = mr.Scenario().updated({**SHORT, **changes})
        r = mr.simulate(sc)
    m = r.metrics
    assert m["diverged"] or all(np.isfinite(m[k]) for k in ("peak_abs_error_mm", "max_abs_u", "min_wall_clearance_mm"))


def test_minus_zero_amplitude_is_plain_zero():
    assert math.copysign(1.0, mr.Scenario().updated({"sensor.amplitude": -0.0}).sensor.amplitude) == 1.0


@pytest.mark.parametrize("start, to", [([1.0], [1.0]), ([-1.0], [-1.0]), ([1.0, 0.99], [1.0, 1.0])])
def test_a_far_start_within_the_limit_runs_as_at_the_origin(start, to):
    # The physics is the same anywhere: at the largest coordinate the run is the origin's run, shifted.
    far = mr.Scenario().updated({**SHORT, "trajectory.start": start, "trajectory.segments": _seg(to)})
    home = [0.0] * len(start)
    near = mr.Scenario().updated({**SHORT, "trajectory.start": home,
                                  "trajectory.segments": _seg([t - s for s, t in zip(start, to)])})
    a, b = mr.simulate(far).metrics, mr.simulate(near).metrics
    assert not a["diverged"] and a["peak_abs_error_mm"] > 0.01
    for key in ("peak_abs_error_mm", "max_abs_u", "min_wall_clearance_mm"):
        assert a[key] == pytest.approx(b[key], rel=1e-6), key


def test_a_bead_started_far_from_its_path_is_reported_diverged():
    # Through python-control one may start the plant anywhere: 1 m from the path is a divergence, and the
    # wall is hit, not "peak |e| 0.0 mm, no wall contact".
    sc = mr.Scenario().updated(SHORT)
    loop = build_loop(sc)
    x0 = initial_state(sc, loop)
    x0[list(loop.state_labels).index("plant_p[0]")] = 1.0
    with np.errstate(all="ignore"):
        resp = control.input_output_response(loop, sc.simulation.times, 0, x0)
    m = scenario_metrics(sc, resp.time, mr.signal(resp, "p_d"), mr.signal(resp, "p"), mr.signal(resp, "u_sat"))
    assert m["diverged"] and m["wall_contact"]
    assert m["peak_abs_error_mm"] >= 999.0


# ---------------------------------------------------------------------------------------------------
# python-control's params= path: the blocks' prepare validates the same way
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("scenario, params, pattern", [
    ({"sensor.noise": "uniform", "filter.placement": "kalman"}, {"sensor.amplitude": 1e300},
     r"^sensor\.amplitude = 1e\+300: must be >= 0 and <= 1$"),
    ({"sensor.noise": "uniform", "filter.placement": "observer"}, {"sensor.amplitude": 1e300},
     r"^sensor\.amplitude = 1e\+300: must be >= 0 and <= 1$"),
    ({"filter.placement": "observer"}, {"controller.Gbar": 5e-324}, r"^controller\.Gbar = 5e-324: the observer's b̄"),
    ({}, {"blood.flow.frequency": 250.0}, r"^blood\.flow\.frequency = 250\.0: must be < 250 Hz"),
    ({}, {"blood.density": 5e-324}, r"^blood\.density = 5e-324: must be >= 0\.001"),
    ({}, {"bead.density": 5e-324}, r"^bead\.density = 5e-324: must be >= 0\.001"),       # was ZeroDivisionError
    ({}, {"blood.viscosity": 10**400}, r"^blood\.viscosity = an integer of about 401 digits"),
])
def test_params_path_refuses_the_same(scenario, params, pattern):
    sc = mr.Scenario().updated({**SHORT, **scenario})
    loop = build_loop(sc)
    assert set(params) <= set(loop.params)
    with pytest.raises(ParameterError, match=pattern):
        control.input_output_response(loop, sc.simulation.times, 0, initial_state(sc, loop), params=params)


# ---------------------------------------------------------------------------------------------------
# The command line: one line on stderr, exit status 2
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, pattern", [
    ("[trajectory]\nstart = [1e300]\n[[trajectory.segments]]\nto = [1e300]\nduration = 1.0\n",
     r"trajectory\.segments\[0\]\.to\[0\] = 1e\+300: must be >= -1 and <= 1$"),
    ("[[trajectory.segments]]\nto = [0.01]\nduration = 1e300\n",
     r"trajectory\.segments\[0\]\.duration = 1e\+300: must be >= 1e-06 and <= 1e\+06$"),
    ("[simulation]\naxes = ['x', 'y']\n[trajectory]\npreset = 'thesis-2d'\n",
     r"simulation\.axes = \['x', 'y'\]: leaves out z"),
    ("[sensor]\nnoise = 'uniform'\namplitude = 1e300\n[filter]\nplacement = 'kalman'\n",
     r"sensor\.amplitude = 1e\+300: must be >= 0 and <= 1$"),
    ("[disturbance]\nforce = 1" + "0" * 400 + "\n",
     r"disturbance\.force = an integer of about 401 digits: must be finite"),
])
def test_cli_one_line(tmp_path, capsys, text, pattern):
    f = tmp_path / "s.toml"
    f.write_text("[simulation]\nduration = 0.02\n" + text if not text.startswith("[simulation]")
                 else text.replace("[simulation]\n", "[simulation]\nduration = 0.02\n"))
    assert main(["simulate", str(f), "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrcontrol: error: "), lines
    assert re.search(pattern, lines[0]), lines[0]
    assert not (tmp_path / "out").exists()
