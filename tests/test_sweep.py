"""Sweeps: members, agreement with simulate, executors (threads, processes, Dask), bad grids, the CLI."""

import json
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError, UnknownKeyError
from mrcontrol.metrics import METRIC_KEYS
from mrcontrol.sweeps import parse_grid_spec, sweep, sweep_members

SHORT = mr.Scenario().updated({"simulation.duration": 0.6, "sensor.noise": "uniform"})
GRID = {"controller.Gbar": [0.0005, 0.001], "controller.Ktsm": [0.0, 120.0, 240.0]}


@pytest.fixture(scope="module")
def serial():
    return sweep(SHORT, GRID, seeds=[3, 7])


def _same(a, b):
    assert a.columns == b.columns and len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            assert ra[k] == rb[k] or (ra[k] != ra[k] and rb[k] != rb[k]), k      # NaN (empty window) == NaN


def test_members_are_the_product_of_grid_and_seeds(serial):
    assert len(serial) == 2 * 3 * 2
    assert serial.columns == ["controller.Gbar", "controller.Ktsm", "seed"] + list(METRIC_KEYS)
    combos = {(r["controller.Gbar"], r["controller.Ktsm"], r["seed"]) for r in serial}
    assert len(combos) == 12
    assert sorted(set(serial.column("seed").tolist())) == [3, 7]


@pytest.mark.parametrize("row", [0, 5, 11])
def test_member_equals_simulate_with_its_seed(serial, row):
    r = serial[row]
    sc = SHORT.updated({"controller.Gbar": r["controller.Gbar"], "controller.Ktsm": r["controller.Ktsm"],
                        "simulation.seed": r["seed"]})
    m = mr.simulate(sc).metrics
    for k in METRIC_KEYS:
        if isinstance(m[k], bool):
            assert r[k] is m[k], k
        else:
            assert r[k] == pytest.approx(m[k], rel=1e-12, abs=1e-15, nan_ok=True), k


def test_different_seeds_differ(serial):
    a = [r for r in serial if r["seed"] == 3][0]
    b = [r for r in serial if r["seed"] == 7][0]
    assert a["u_total_variation"] != b["u_total_variation"]


@pytest.mark.parametrize("make", [lambda: ThreadPoolExecutor(2), lambda: ProcessPoolExecutor(2)])
def test_executors_give_the_serial_result(serial, make):
    with make() as ex:
        _same(sweep(SHORT, GRID, seeds=[3, 7], executor=ex, batch_size=5), serial)


def test_dask_local_cluster_gives_the_serial_result(serial):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            _same(sweep(SHORT, GRID, seeds=[3, 7], executor=client.get_executor(), batch_size=4), serial)


def test_structural_grid_splits_batches():
    t = sweep(SHORT, {"filter.placement": ["none", "acceleration"]}, seeds=1)
    assert [r["filter.placement"] for r in t] == ["none", "acceleration"]
    assert t[0]["u_total_variation"] != t[1]["u_total_variation"]


@pytest.mark.parametrize("spec, key, values", [
    ("controller.Gbar=0.0002:0.004:20", "controller.Gbar", np.linspace(0.0002, 0.004, 20).tolist()),
    ("controller.Ktsm=0:400:21", "controller.Ktsm", np.linspace(0, 400, 21).tolist()),
    ("blood.flow.mean=0.03,0.045", "blood.flow.mean", [0.03, 0.045]),
    ("actuator.u_max=0.07", "actuator.u_max", [0.07]),
])
def test_grid_spec(spec, key, values):
    assert parse_grid_spec(spec) == (key, values)


@pytest.mark.parametrize("spec, error, message", [
    ("controller.Gbr=1:2:3", UnknownKeyError, "--grid controller.Gbr: unknown scenario key"),
    ("controller.Gbar=", ParameterError, "--grid controller.Gbar: empty range"),
    ("controller.Gbar=1:2:0", ParameterError, "empty range"),
    ("controller.Gbar=a:2:3", ParameterError, "'a' is not a number"),
    ("controller.Gbar=1,x", ParameterError, "'x' is not a number"),
    ("controller.Gbar", ParameterError, "must be KEY=START:STOP:NUM"),
    ("controller.Gbar=1:2", ParameterError, "must be START:STOP:NUM"),
])
def test_bad_grid_spec(spec, error, message):
    with pytest.raises(error, match=message):
        parse_grid_spec(spec)


def test_bad_grid_in_the_api():
    with pytest.raises(UnknownKeyError, match="unknown scenario key"):
        sweep_members(SHORT, {"controler.Gbar": [1.0]}, 1)
    with pytest.raises(ParameterError, match="empty range"):
        sweep_members(SHORT, {"controller.Gbar": []}, 1)
    with pytest.raises(ParameterError, match="controller.Gbar = -1.0: must be > 0"):
        sweep(SHORT, {"controller.Gbar": [-1.0]}, 1)


def test_cli_sweep(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("[simulation]\nduration = 0.4\n[sensor]\nnoise = \"uniform\"\n")
    out = tmp_path / "out"
    assert main(["sweep", str(f), "--grid", "controller.Gbar=0.0005:0.001:2", "--grid",
                 "controller.Ktsm=0:120:2", "--seeds", "2", "--quiet", "--out", str(out)]) == 0
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert len(rows) == 8
    lines = (out / "sweep.csv").read_text().splitlines()
    assert lines[0].startswith("controller.Gbar,controller.Ktsm,seed,error_min_mm") and len(lines) == 9
    assert (out / "heatmap.png").stat().st_size > 10_000
    assert "8 runs" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--grid", "controller.Gbr=1:2:3"], "--grid controller.Gbr: unknown scenario key"),
    (["--grid", "controller.Gbar=1:2:0"], "empty range"),
    (["--grid", "controller.Gbar=x"], "'x' is not a number"),
    (["--grid", "controller.Gbar=0.001", "--seeds", "0"], "--seeds = 0: must be >= 1"),
    (["--grid", "controller.Gbar=0.001", "--metric", "peak"], "--metric 'peak': must be one of"),
])
def test_cli_sweep_bad_input(tmp_path, capsys, args, message):
    f = tmp_path / "s.toml"
    f.write_text("")
    assert main(["sweep", str(f), *args, "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrcontrol: error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()
