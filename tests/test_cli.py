"""The command line: outputs of `simulate`, one-line errors with a non-zero exit, atomic outputs."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from mrcontrol.cli import main
from mrcontrol.metrics import METRIC_KEYS

SHORT = """
[simulation]
duration = 1.5
[controller]
Gbar = 0.003
law = "tdc"
[actuator]
u_max = 0.07
"""


def test_simulate_engines_write_the_same_files(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SHORT)
    assert main(["simulate", str(f), "--out", str(tmp_path / "fast")]) == 0
    assert main(["simulate", str(f), "--out", str(tmp_path / "pc"), "--engine", "python-control"]) == 0
    for name in ("timeseries.csv", "metrics.json"):
        assert (tmp_path / "fast" / name).read_bytes() == (tmp_path / "pc" / name).read_bytes(), name
    assert main(["simulate", str(f), "--out", str(tmp_path / "x"), "--engine", "numba"]) == 2
    assert "invalid choice: 'numba'" in capsys.readouterr().err


def test_simulate_writes_outputs(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SHORT)
    out = tmp_path / "out"
    assert main(["simulate", str(f), "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(METRIC_KEYS) <= set(metrics)
    assert metrics["max_abs_u"] == pytest.approx(0.07)
    assert metrics["transient_peak_mm"] == pytest.approx(1.23, rel=0.1)   # Fig. 3-4b's transient
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "p_z", "v_z", "p_d_z", "e_z", "u_z", "u_sat_z", "y_z"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (751, 8)
    np.testing.assert_allclose(data[:, 0], np.arange(751) * 0.002, atol=1e-12)
    np.testing.assert_allclose(data[:, 4], data[:, 3] - data[:, 1], atol=1e-12)   # e = p_d - p
    assert np.max(np.abs(data[:, 6])) <= 0.07 + 1e-12
    assert (out / "plot.png").stat().st_size > 10_000
    assert "peak |e|" in capsys.readouterr().out


@pytest.mark.parametrize("text, message", [
    ("[controller]\nGbr = 1\n", "unknown key controller.Gbr"),
    ("[controler]\nGbar = 1\n", r"unknown section \[controler\]"),
    ("[bead]\nradius = -1.0\n", r"bead.radius = -1.0: must be >= 1e-07"),
    ("[bead]\ndensity = 0\n", r"bead.density = 0.0: must be >= 0.001 and <= 100000"),
    ("[blood]\nviscosity = -5e-3\n", r"blood.viscosity = -0.005: must be >= 1e-06 and <= 1e.06"),
    ("[simulation]\nsample_time = 0\n", r"simulation.sample_time = 0.0: must be >= 1e-06 and <= 1"),
    ("[controller]\ngamma = 1.0\n", r"controller.gamma = 1.0: must be > 0 and < 1"),
    ("[simulation]\nduration = 5.001\n", r"simulation.duration = 5.001: must be a whole number"),
    ("[controller\nGbar = 1\n", "is not valid TOML"),
    ("[sensor]\nnoise = \"pink\"\n", r"sensor.noise = 'pink': must be one of"),
])
def test_bad_scenario_one_line(tmp_path, capsys, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mrcontrol: error: ")
    assert "Traceback" not in err
    import re
    assert re.search(message, err), err
    assert not out.exists()                 # nothing written


def test_missing_file(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "cannot read scenario file" in capsys.readouterr().err


def test_unknown_figure(capsys, tmp_path):
    assert main(["reproduce", "--quiet", "--out", str(tmp_path), "3-99"]) == 2
    assert "figure '3-99': unknown" in capsys.readouterr().err


def test_reproduce_one_figure(tmp_path, capsys):
    assert main(["reproduce", "--quiet", "--out", str(tmp_path), "3-8"]) == 0
    assert (tmp_path / "fig_3-8.png").exists() and not (tmp_path / "fig_3-5b.png").exists()
    data = json.loads((tmp_path / "results.json").read_text())
    assert list(data["figures"]) == ["3-8"]
    assert "1/1 figures match" in capsys.readouterr().out


def test_console_script_installed(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mrcontrol", "simulate", "missing.toml"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.startswith("mrcontrol: error: cannot read scenario file")
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_analyze_writes_the_report(tmp_path, capsys):
    out = tmp_path / "an"
    assert main(["analyze", "--quiet", "--seeds", "2", "--out", str(out)]) == 0
    data = json.loads((out / "analysis.json").read_text())
    for key in ("desired_poles", "damping_ratio", "natural_frequency", "closed_loop_spectral_radius",
                "gbar_critical", "gain_margin", "phase_margin"):
        assert key in data, key
    assert data["desired_poles"] == [[-10.0, 0.0], [-10.0, 0.0]] and data["damping_ratio"] == 1.0
    assert set(data["gbar_critical"]) == {"delayed", "central"}
    assert 0.003 < data["gbar_critical"]["delayed"] < 0.004
    assert abs(data["gbar_critical_nonlinear"]["delayed"] / data["gbar_critical"]["delayed"] - 1) < 0.05
    assert data["operating_point"]["trim_command_found"][0] == pytest.approx(
        data["operating_point"]["trim_command_hand"][0], rel=1e-8)
    for png in ("desired_dynamics", "stability", "bode", "noise_paths"):
        assert (out / f"{png}.png").stat().st_size > 10_000
    md = (out / "analysis.md").read_text()
    assert "drops out of the linear model" in md and "Ranking by std u*" in md
    assert "spectral radius" in capsys.readouterr().out


def test_analyze_without_operating_point(tmp_path, capsys):
    f = tmp_path / "heavy.toml"
    f.write_text("[bead]\ndensity = 20000.0\n[actuator]\nu_max = 0.07\n")
    assert main(["analyze", str(f), "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrcontrol: error: no operating point: holding the bead needs") and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_version(capsys):
    import mrcontrol
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"mrcontrol {mrcontrol.__version__}"
    assert mrcontrol.__version__ == "0.1.0"          # pyproject.toml's version, read from the install


@pytest.mark.parametrize("command, listed", [
    ("reproduce", lambda: __import__("mrcontrol.studies.reproduce", fromlist=["x"]).figure_ids()),
    ("sweep", lambda: METRIC_KEYS),
])
def test_help_lists_the_choices(command, listed, capsys):
    assert main([command, "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    names = list(listed())
    assert len(names) >= 12
    assert ", ".join(names) in text


@pytest.mark.parametrize("changes, blocks", [({}, 9), ({"filter": {"placement": "kalman"}}, 10)])
def test_diagram_writes_the_three_files(tmp_path, capsys, changes, blocks):
    import hashlib

    from mrcontrol.closed_loop import build_loop
    from mrcontrol.drawing import diagram_dot, embedded_dot_sha256
    from mrcontrol.scenario import scenario_from_dict
    from mrcontrol.toml_text import scenario_toml
    sc = scenario_from_dict(changes)
    path = tmp_path / "s.toml"
    path.write_text(scenario_toml(sc))
    assert main(["diagram", str(path), "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert f"{blocks} blocks ->" in out and "ctrl.u[0]    -> ctrl.u_cmd[0]" in out
    dot = (tmp_path / "d" / "diagram.dot").read_text()
    assert dot == diagram_dot(build_loop(sc))
    assert embedded_dot_sha256(tmp_path / "d" / "diagram.svg") == hashlib.sha256(dot.encode()).hexdigest()
    assert (tmp_path / "d" / "diagram.mmd").read_text().startswith("flowchart LR")
