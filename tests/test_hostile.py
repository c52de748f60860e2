"""Scenarios the thesis never ran: every command is right, or refuses in one line (issue 9, sections 4-8).

Each case here failed before its fix: a traceback, a hang, or an answer that meant something else.
"""

import json
import os
import re
import stat

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.blocks.actuator import saturate
from mrcontrol.cli import main, timeseries_csv
from mrcontrol.errors import ParameterError, ScenarioFileError
from mrcontrol.studies.analysis_report import analyze

SHORT = {"simulation.duration": 0.02}


def _cli(tmp_path, text, *extra, command="simulate"):
    f = tmp_path / "s.toml"
    f.write_text(text)
    return main([command, str(f), "--out", str(tmp_path / "out"), *extra])


def _one_line(capsys, pattern):
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mrcontrol: error: ")
    assert re.search(pattern, lines[0]), lines[0]


# ---------------------------------------------------------------------------------------------------
# 4. Scenario combinations that meant something else
# ---------------------------------------------------------------------------------------------------

def test_the_2d_preset_brings_its_vessel():
    # Before: a vertical vessel, which the 45° path leaves (clearance -9.3 mm, wall contact, no word).
    sc = mr.Scenario().updated({"trajectory.preset": "thesis-2d", "simulation.duration": 1.5,
                                "actuator.u_max": 0.07})
    np.testing.assert_allclose(sc.geometry[1], [np.sqrt(0.5)] * 2, rtol=1e-15)
    m = mr.simulate_batch([sc]).metrics
    assert not m["wall_contact"][0]
    assert 0.4 < m["min_wall_clearance_mm"][0] < 0.7       # measured 0.549 mm: the bead stays inside


@pytest.mark.parametrize("changes, pattern", [
    ({"trajectory.preset": "thesis-2d", "vessel.direction": [0.0, 1.0]},
     r"trajectory\.segments\[0\]\.to = \[0\.01, 0\.01\]: outside the vessel.*set \[vessel\] direction"),
    ({"simulation.axes": ["x", "z"]},
     r"simulation\.axes = \['x', 'z'\]: must have one axis per trajectory coordinate \(1\); for 2 axes give "
     r"trajectory\.start and segments with 2 values or trajectory\.preset = 'thesis-2d'"),
    ({"simulation.axes": ["x", "y", "z"]}, r"for 3 axes give trajectory\.start and segments with 3 values$"),
])
def test_combinations_refused_with_the_fix(changes, pattern):
    with pytest.raises(ParameterError, match=pattern):
        mr.Scenario().updated(changes)


# ---------------------------------------------------------------------------------------------------
# 5. A run that blows up is reported, never raised (NaN and inf included)
# ---------------------------------------------------------------------------------------------------

BLOW_UPS = [
    {"controller.Gbar": 1.0, "controller.Ktsm": 1e6},
    {"blood.flow.mean": 1e6},
    {"disturbance.force": -1e10, "simulation.duration": 1.1},
    {"blood.drag_scale": 1e300},
]


@pytest.mark.parametrize("changes", BLOW_UPS)
def test_a_non_finite_run_is_reported_by_both_engines(changes):
    sc = mr.Scenario().updated(changes)
    r = mr.simulate(sc)
    b = mr.simulate_batch([sc]).metrics
    assert r.metrics["diverged"] is True and bool(b["diverged"][0])
    n = len(r.response.time)
    assert n < sc.simulation.n_steps + 1                           # the finite part only
    assert np.all(np.isfinite(mr.signal(r.response, "p")))
    for k in ("peak_abs_error_mm", "max_abs_u", "u_total_variation"):
        assert np.isfinite(r.metrics[k]), k
        assert r.metrics[k] == pytest.approx(float(b[k][0]), rel=1e-12, abs=1e-300), k


def test_a_blow_up_through_the_command_line_exits_0(tmp_path, capsys):
    rc = _cli(tmp_path, "[controller]\nGbar = 1.0\nKtsm = 1e6\n")
    assert rc == 0, capsys.readouterr().err
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["diverged"] is True and m["wall_contact"] is True
    assert m["peak_abs_error_mm"] is not None and np.isfinite(m["peak_abs_error_mm"])
    assert "diverged True" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------------
# 6. Degenerate numbers: one line on stderr, exit status 2
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, pattern", [
    ("[simulation]\nduration = 1e-12\n", r"simulation\.duration = 1e-12: must be a whole number of sample "
                                        r"times .*at least one"),
    ("[simulation]\nsample_time = 5e-324\n", r"simulation\.sample_time = 5e-324: must be >= 1e-06 and <= 1"),
    ("[simulation]\nsample_time = 1e300\n", r"simulation\.sample_time = 1e\+300: must be >= 1e-06 and <= 1"),
    ("[bead]\nradius = 1e-120\n", r"bead\.radius = 1e-120: must be >= 1e-07"),
    ("[simulation]\nduration = 1e9\n", r"simulation\.duration = 1000000000\.0: must be > 0 and <= 2000"),
    ("[simulation]\nsubsteps = 9223372036854775807\n", r"simulation\.substeps = 9223372036854775807: must be "
                                                      r">= 1 and <= 100"),
    ("[simulation]\nseed = 1.5\n", r"simulation\.seed = 1\.5: must be an integer"),
])
def test_degenerate_numbers_are_one_line(tmp_path, capsys, text, pattern):
    assert _cli(tmp_path, text) == 2
    _one_line(capsys, pattern)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("seeds, pattern", [
    ("0", r"--seeds = 0: must be >= 1 and <= 100000$"),
    ("-1", r"--seeds = -1: must be >= 1 and <= 100000$"),
    ("2.5", r"argument --seeds: invalid int value: '2\.5' \(see mrcontrol analyze --help\)$"),
])
def test_analyze_refuses_no_seeds(tmp_path, capsys, seeds, pattern):
    assert main(["analyze", "--seeds", seeds, "--out", str(tmp_path / "an"), "--quiet"]) == 2
    _one_line(capsys, pattern)
    assert not (tmp_path / "an").exists()


@pytest.mark.parametrize("seeds", [0, -1, 2.5, True])
def test_analyze_api_refuses_no_seeds(seeds):
    with pytest.raises(ParameterError, match=rf"seeds = {seeds!r}: must be (>= 1|an integer)"):
        analyze(seeds=seeds, progress=False)


def test_a_deeply_nested_toml_value_is_one_line(tmp_path, capsys):
    assert _cli(tmp_path, "[controller]\nGbar = " + "[" * 100_000 + "]" * 100_000 + "\n") == 2
    _one_line(capsys, r"nested too deeply")
    with pytest.raises(ScenarioFileError, match="nested too deeply"):
        mr.load_scenario(tmp_path / "s.toml")


def test_a_usage_error_is_one_line(capsys):
    assert main(["simulate"]) == 2
    _one_line(capsys, r"the following arguments are required: scenario")


def test_a_file_name_that_is_not_utf8(tmp_path, capsys):
    name = os.fsdecode(b"sc\xff\xfe.toml")                 # surrogates, as Python keeps such bytes
    path = os.path.join(str(tmp_path), name)
    with open(path, "w") as fh:
        fh.write("[simulation]\nduration = 0.02\n")
    assert main(["simulate", path, "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "plot.png").stat().st_size > 1000


# ---------------------------------------------------------------------------------------------------
# 7. Input accepted silently that meant something else
# ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("data, pattern", [
    ({"trajectory": {"start": [0.0], "segments": []}}, r"trajectory\.segments = \[\]: must have at least one"),
    ({"filter": {"initial_covariance": [True, True, True]}},
     r"filter\.initial_covariance = \[True, True, True\]: must be 3 variances or a 3x3 matrix"),
    ({"filter": {"initial_covariance": ["1", "1", "1"]}}, r"must be 3 variances or a 3x3 matrix"),
    ({"filter": {"time_constant": 1e-20}}, r"filter\.time_constant = 1e-20: must be >= 2e-09 s "
                                          r"\(simulation\.sample_time x 1e-06\)"),
    ({"vessel": {"point": [0.001]}}, r"vessel\.point = \[0\.001\]: only for two or three axes"),
    ({"simulation": {"axes": ["x"]}}, r"a 1-D model runs along a vertical vessel, on z, where gravity acts"),
])
def test_silent_meanings_are_refused(data, pattern):
    with pytest.raises(ParameterError, match=pattern):
        mr.scenario_from_dict(data)


@pytest.mark.parametrize("changes", [
    {"trajectory.start": [0.0], "trajectory.preset": "thesis-1d"},
    {"trajectory.preset": "thesis-1d", "trajectory.start": [0.0]},
])
def test_updated_refuses_a_preset_with_a_start_in_either_order(changes):
    with pytest.raises(ParameterError, match=r"give either trajectory\.preset or trajectory\.start"):
        mr.Scenario().updated(changes)


def test_updated_with_a_table_changes_only_its_keys():
    sc = mr.Scenario().updated({"controller.Ktsm": 300.0}).updated({"controller": {"Gbar": 0.003}})
    assert sc.controller.Gbar == 0.003 and sc.controller.Ktsm == 300.0
    sc = mr.Scenario().updated({"blood": {"flow": {"mean": 0.01}}})
    assert sc.flow.mean == 0.01 and sc.flow.amplitude == mr.Scenario().flow.amplitude


@pytest.mark.parametrize("changes, unit", [
    ({"vessel.direction": [6.49924149407806e-309]}, [1.0]),       # found by the fuzzer: 1/0 on stderr
    ({"trajectory.preset": "thesis-2d", "vessel.direction": [1e-308, 1e-308]}, [np.sqrt(0.5)] * 2),
])
def test_a_tiny_vessel_direction_is_still_a_direction(changes, unit):
    with np.errstate(all="raise"):
        np.testing.assert_allclose(mr.Scenario().updated(changes).geometry[1], unit, rtol=1e-15)


def test_norm_saturation_of_a_nan_axis_limits_every_axis():
    u = saturate(np.array([[np.nan, 0.0], [5.0, 5.0]]), 0.07, norm=True)
    assert np.all(np.isnan(u[:, 0]))                     # before: the second axis passed at 5 T/m
    np.testing.assert_allclose(u[:, 1], [0.0, 0.07])


@pytest.mark.parametrize("call, pattern", [
    (lambda: mr.Scenario().updated(None), r"changes = None: must be a dict of dotted scenario keys"),
    (lambda: mr.Scenario().updated({1: 2}), r"scenario key 1: must be a non-empty string"),
    (lambda: mr.simulate("file.toml"), r"simulate\(scenario='file\.toml'\): must be a Scenario .*load_scenario"),
    (lambda: mr.simulate_batch(["x"]), r"scenarios\[0\] = 'x': must be a Scenario"),
    (lambda: mr.simulate_batch([]), r"scenarios = \[\]: need at least one scenario"),
    (lambda: mr.simulate_batch(mr.Scenario().updated(SHORT), record="p_d"),
     r"record = 'p_d': must be a list of signal names, e.g. \['p_d'\]"),
])
def test_wrong_types_in_the_api_are_parameter_errors(call, pattern):
    with pytest.raises(ParameterError, match=pattern):
        call()


# ---------------------------------------------------------------------------------------------------
# 8. Outputs: the umask, whole or nothing, found unwritable early, full precision
# ---------------------------------------------------------------------------------------------------

def test_outputs_respect_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        assert _cli(tmp_path, "[simulation]\nduration = 0.02\n") == 0
    finally:
        os.umask(old)
    out = tmp_path / "out"
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    for name in ("metrics.json", "timeseries.csv", "plot.png"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o640, name


@pytest.mark.parametrize("error", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_run_leaves_nothing(tmp_path, monkeypatch, error):
    import mrcontrol.plotting as plotting

    def fail(*args, **kwargs):             # after the run, after plot.png's figure: mid-way through writing
        raise error("stop")

    monkeypatch.setattr(plotting, "save_figure", lambda fig, path: (open(path, "wb").close(), fail()))
    if error is KeyboardInterrupt:
        assert _cli(tmp_path, "[simulation]\nduration = 0.02\n") == 130
    else:
        with pytest.raises(RuntimeError):
            _cli(tmp_path, "[simulation]\nduration = 0.02\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]     # no out/, no .tmp-*


def test_an_existing_output_folder_is_replaced_file_by_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "metrics.json").write_text("old")
    assert _cli(tmp_path, "[simulation]\nduration = 0.02\n") == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "metrics.json").read_text())["diverged"] is False
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]


def test_an_unwritable_out_is_found_before_the_run(tmp_path, capsys, monkeypatch):
    import mrcontrol.single_run as simulation
    ran = []
    monkeypatch.setattr(simulation, "simulate", lambda *a, **k: ran.append(1))
    (tmp_path / "file").write_text("")
    f = tmp_path / "s.toml"
    f.write_text("[simulation]\nduration = 0.02\n")
    assert main(["simulate", str(f), "--out", str(tmp_path / "file" / "out")]) == 2
    assert ran == []
    _one_line(capsys, r"cannot make the output folder, a file is in the way: .*file$")


def test_timeseries_keeps_full_precision():
    r = mr.simulate(mr.Scenario().updated({**SHORT, "sensor.noise": "uniform"}))
    data = np.loadtxt(timeseries_csv(r).splitlines()[1:], delimiter=",")
    np.testing.assert_array_equal(data[:, 1], mr.signal(r.response, "p")[0])
    np.testing.assert_array_equal(data[:, -1], mr.signal(r.response, "y")[0])
