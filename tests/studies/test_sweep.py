"""Sweeps: members, agreement with simulate, executors (threads, processes, Dask), bad grids, the CLI."""

import json
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError, UnknownKeyError
from mrcontrol.metrics import METRIC_KEYS
from mrcontrol.studies import sweep as sweeps
from mrcontrol.studies.sweep import parse_grid_spec, sweep, sweep_members

SHORT = mr.Scenario().updated({"simulation.duration": 0.6, "sensor.noise": "uniform"})
GRID = {"controller.Gbar": [0.0005, 0.001], "controller.Ktsm": [0.0, 120.0, 240.0]}
TINY = mr.Scenario().updated({"simulation.duration": 0.1, "sensor.noise": "uniform"})     # 51 samples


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


@pytest.mark.slow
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
    ("controller.Gbar=0.001:0.001:1", "controller.Gbar", [0.001]),
    ("controller.Gbar=1:2:3.0", "controller.Gbar", [1.0, 1.5, 2.0]),
    ("simulation.seed=1,2", "simulation.seed", [1, 2]),
    ("simulation.seed=3.0, 4", "simulation.seed", [3, 4]),
    ("simulation.seed=0:6:4", "simulation.seed", [0, 2, 4, 6]),
    ("simulation.substeps=1:4:4", "simulation.substeps", [1, 2, 3, 4]),
])
def test_grid_spec(spec, key, values):
    got_key, got = parse_grid_spec(spec)
    assert (got_key, got) == (key, values)
    assert [type(v) for v in got] == [type(v) for v in values]          # 1 == 1.0, so check the types too


@pytest.mark.parametrize("spec, error, message", [
    ("controller.Gbr=1:2:3", UnknownKeyError, "--grid controller.Gbr: unknown scenario key"),
    ("controller.Gbar=", ParameterError, "--grid controller.Gbar: empty range"),
    ("controller.Gbar=1:2:0", ParameterError, "empty range"),
    ("controller.Gbar=a:2:3", ParameterError, "'a' is not a number"),
    ("controller.Gbar=1,x", ParameterError, "'x' is not a number"),
    ("controller.Gbar", ParameterError, "must be KEY=START:STOP:NUM"),
    ("controller.Gbar=1:2", ParameterError, "must be START:STOP:NUM"),
    ("controller.Gbar=1:x:3", ParameterError, "'x' is not a number"),
    ("controller.Gbar=1:2:x", ParameterError, r"NUM = 'x' must be a whole number >= 1"),
    ("controller.Gbar=1:2:2.5", ParameterError, r"NUM = '2.5' must be a whole number >= 1"),
    ("controller.Gbar=1:2:inf", ParameterError, r"NUM = 'inf' must be a whole number >= 1"),
    ("controller.Gbar=1:2:nan", ParameterError, r"NUM = 'nan' must be a whole number >= 1"),
    ("controller.Gbar=1:2:-1", ParameterError, r"NUM = '-1' must be a whole number >= 1"),
    ("controller.Gbar=1:2:1e12", ParameterError, r"NUM = '1e12': at most 1000000 values"),
    ("controller.Gbar=1:2:1", ParameterError, r"NUM = 1 gives START only; STOP = 2.0 would be ignored"),
    ("controller.Gbar=1,,2", ParameterError, r"--grid controller.Gbar: an empty value in '1,,2'"),
    ("=1,2", ParameterError, r"--grid '=1,2': the KEY before '=' is empty"),
    ("controller=1", ParameterError, r"--grid controller: a section, not a key"),
    ("simulation.seed=1.5,2", ParameterError, r"--grid simulation.seed: '1.5' is not an integer"),
    ("simulation.seed=0:5:4", ParameterError, r"simulation.seed=0:5:4 gives 1.66+7, not an integer"),
])
def test_bad_grid_spec(spec, error, message):
    with pytest.raises(error, match=message):
        parse_grid_spec(spec)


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
    (["--grid", "controller.Gbar"], "--grid 'controller.Gbar': must be KEY=START:STOP:NUM"),
    (["--grid", "controller.Gbar=1:2:2.5"], "NUM = '2.5' must be a whole number >= 1"),
    (["--grid", "controller.Gbar=1:2:inf"], "NUM = 'inf' must be a whole number >= 1"),
    (["--grid", "controller.Gbar=1:2:-3"], "NUM = '-3' must be a whole number >= 1"),
    (["--grid", "controller.Gbar=0.001,0.001"], "the value 0.001 appears more than once"),
    (["--grid", "simulation.seed=0:5:4"], "gives 1.6666666666666667, not an integer"),
    (["--grid", "simulation.seed=1,2", "--seeds", "2"], "--seeds and --grid simulation.seed both set the seeds"),
    (["--grid", "controller.Gbar=0.001", "--workers", "0"], "--workers = 0: must be >= 1"),
])
def test_cli_sweep_bad_input(tmp_path, capsys, args, message):
    f = tmp_path / "s.toml"
    f.write_text("")
    assert main(["sweep", str(f), *args, "--quiet", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrcontrol: error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def _seeds_of(members):
    return [seed for _, seed, sc in members if sc.simulation.seed == seed]


@pytest.mark.parametrize("seeds, expected", [
    (None, [0]),
    (1, [0]),
    (3, [0, 1, 2]),
    (np.int64(2), [0, 1]),
    ([5, 2], [5, 2]),
    ((4,), [4]),
    (range(1, 3), [1, 2]),
    (np.array([7, 0]), [7, 0]),
])
def test_seeds(seeds, expected):
    assert _seeds_of(sweep_members(TINY, {}, seeds)) == expected


@pytest.mark.parametrize("seeds, message", [
    ([1.5], r"seeds\[0\] = 1.5: must be an integer >= 0"),
    ([2, True], r"seeds\[1\] = True: must be an integer >= 0"),
    ([2, -1], r"seeds\[1\] = -1: must be an integer >= 0"),
    ([], r"seeds = \[\]: must be a non-empty list of seeds \(or a count N >= 1\)"),
    ([3, 1, 3], r"seeds = \[3, 1, 3\]: seed 3 appears more than once"),
    (2.5, r"seeds = 2.5: must be a count N >= 1 \(seeds 0 … N-1\) or a non-empty list of integer seeds"),
    (True, r"seeds = True: must be a count N >= 1"),
    ("3", r"seeds = '3': must be a count N >= 1"),
    ({1, 2}, r"seeds = \{1, 2\}: must be a count N >= 1"),
    (0, r"seeds = 0: must be >= 1 \(a count N means seeds 0 … N-1\)"),
    (-1, r"seeds = -1: must be >= 1"),
])
def test_bad_seeds(seeds, message):
    with pytest.raises(ParameterError, match=message):
        sweep(TINY, {"controller.Gbar": [0.001]}, seeds=seeds)


def test_the_scenario_seed_is_kept_without_seeds():
    t = sweep(TINY.updated({"simulation.seed": 5}))
    assert t.column("seed").tolist() == [5]
    assert t[0]["u_total_variation"] == sweep(TINY, seeds=[5])[0]["u_total_variation"]


def test_grid_over_the_seed_is_honoured():
    t = sweep(TINY, {"simulation.seed": [1, 2]})
    assert t.column("seed").tolist() == [1, 2] and t.column("simulation.seed").tolist() == [1, 2]
    by_seeds = sweep(TINY, seeds=[1, 2])
    assert [r["u_total_variation"] for r in t] == [r["u_total_variation"] for r in by_seeds]
    with pytest.raises(ParameterError, match=r"seeds = 2 and grid simulation.seed both set the seed"):
        sweep_members(TINY, {"simulation.seed": [1]}, 2)


@pytest.mark.parametrize("grid, values", [
    ({"controller.Gbar": (0.001, 0.002)}, [0.001, 0.002]),
    ({"controller.Gbar": np.array([0.001, 0.002])}, [0.001, 0.002]),
    ({"simulation.substeps": range(1, 3)}, [1, 2]),
])
def test_grid_value_containers(grid, values):
    (key,) = grid
    assert [v[key] for v, _, _ in sweep_members(TINY, grid, 1)] == values


@pytest.mark.parametrize("scenario, grid, error, message", [
    (TINY, {"controller.Gbar": 0.001}, ParameterError,
     r"grid controller.Gbar = 0.001: must be a non-empty list of values"),
    (TINY, {"controller.Gbar": []}, ParameterError, r"grid controller.Gbar = \[\]: must be a non-empty list of values"),
    (TINY, {"filter.placement": "none"}, ParameterError,
     r"grid filter.placement = 'none': must be a non-empty list of values"),
    (TINY, {"controller.Gbar": np.float64(0.001)}, ParameterError,
     r"grid controller.Gbar = .*must be a non-empty list"),
    (TINY, {"controller.Gbar": [0.001, 0.002, 0.001]}, ParameterError,
     r"grid controller.Gbar: the value 0.001 appears more than once"),
    (TINY, {1: [1.0]}, ParameterError, r"grid key 1: must be a dotted scenario key \(a str\)"),
    (TINY, [("controller.Gbar", [0.001])], ParameterError,
     r"grid = \[\('controller.Gbar', \[0.001\]\)\]: must be a dict"),
    (TINY, "controller.Gbar=1:2:3", ParameterError, r"grid = 'controller.Gbar=1:2:3': must be a dict"),
    (TINY, {"controler.Gbar": [1.0]}, UnknownKeyError, r"grid controler.Gbar: unknown scenario key"),
    (TINY, {"controller": [1.0]}, ParameterError, r"grid controller: a section, not a key"),
    (TINY, {"controller.Gbar": [-1.0]}, ParameterError, r"controller.Gbar = -1.0: must be > 0"),
    ("s.toml", {}, ParameterError,
     r"scenario = 's.toml': must be a mrcontrol.Scenario; load a TOML file with mrcontrol.load_scenario first"),
    ({"controller": {"Gbar": 0.001}}, {}, ParameterError, r"scenario = \{'controller'.*must be a mrcontrol.Scenario"),
])
def test_bad_grid_in_the_api(scenario, grid, error, message):
    with pytest.raises(error, match=message):
        sweep(scenario, grid)


@pytest.mark.parametrize("grid, seeds, message", [
    ({}, 10**6 + 1, r"sweep: 1000001 seed\(s\) = 1000001 members; at most 1000000 per sweep"),
    ({}, 10**30, r"sweep: 10{30} seed\(s\) = 10{30} members; at most 1000000"),
    ({"controller.Gbar": range(1, 10**7)}, 1, r"grid controller.Gbar: 9999999 values; at most 1000000"),
    ({"controller.Gbar": range(1, 2001), "controller.Ktsm": range(1000)}, 1,
     r"sweep: 2000 × 1000 grid values × 1 seed\(s\) = 2000000 members; at most 1000000"),
])
def test_too_many_members_are_refused(grid, seeds, message):
    with pytest.raises(ParameterError, match=message):
        sweep(TINY, grid, seeds)


def test_the_member_limit_comes_before_any_member(monkeypatch):
    monkeypatch.setattr(sweeps, "MAX_MEMBERS", 7)
    with pytest.raises(ParameterError, match=r"2 grid values × 4 seed\(s\) = 8 members; at most 7 per sweep"):
        sweep(TINY, {"controller.Gbar": [-1.0, -2.0]}, 4)     # refused before the bad values are even built
    assert len(sweep(TINY, {"controller.Gbar": [0.001]}, 7)) == 7


def test_memory_is_bounded_before_any_run():
    with pytest.raises(ParameterError, match=r"a batch of 100 members × 1000001 samples × 1 axis\(es\) needs about "
                                             r"8.2 GiB \(limit 4 GiB\); lower batch_size \(250\) or simulation"):
        sweep(mr.Scenario().updated({"simulation.duration": 2000.0}), seeds=100)


def test_memory_limit_counts_the_batch(monkeypatch):
    monkeypatch.setattr(sweeps, "MAX_BATCH_BYTES", 10_000)        # 4 members x 51 samples x 88 B = 17952 B
    with pytest.raises(ParameterError, match=r"a batch of 4 members × 51 samples × 1 axis\(es\) needs about "):
        sweep(TINY, seeds=4)
    assert len(sweep(TINY, seeds=4, batch_size=1)) == 4


class _Duck:
    def submit(self, fn, *args):
        return None


def _closed():
    ex = ThreadPoolExecutor(1)
    ex.shutdown()
    return ex


@pytest.mark.parametrize("kwargs, message", [
    ({"executor": "processes"}, r"executor = 'processes': must be a concurrent.futures.Executor instance"),
    ({"executor": ThreadPoolExecutor}, r"executor = <class .*ThreadPoolExecutor'>: must be a concurrent.futures"),
    ({"executor": _Duck()}, r"executor = <.*_Duck object .*>: must be a concurrent.futures.Executor instance"),
    ({"executor": 4}, r"executor = 4: must be a concurrent.futures.Executor instance"),
    ({"executor": _closed()}, r"executor = <.*ThreadPoolExecutor.*>: cannot take work \(cannot schedule new futures"),
    ({"progress": "yes"}, r"progress = 'yes': must be true or false"),
    ({"progress": 1}, r"progress = 1: must be true or false"),
    ({"progress": None}, r"progress = None: must be true or false"),
    ({"batch_size": 0}, r"batch_size = 0: must be an integer >= 1"),
    ({"batch_size": 2.5}, r"batch_size = 2.5: must be an integer >= 1"),
    ({"batch_size": True}, r"batch_size = True: must be an integer >= 1"),
])
def test_bad_run_options(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        sweep(TINY, {"controller.Gbar": [0.001]}, seeds=1, **kwargs)


def test_cli_sweep_over_integer_keys(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text("[simulation]\nduration = 0.1\n[sensor]\nnoise = \"uniform\"\n")
    out = tmp_path / "out"
    assert main(["sweep", str(f), "--grid", "simulation.seed=1,2", "--grid", "simulation.substeps=1:2:2",
                 "--quiet", "--out", str(out)]) == 0
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    assert [(r["simulation.seed"], r["simulation.substeps"], r["seed"]) for r in rows] == [
        (1, 1, 1), (1, 2, 1), (2, 1, 2), (2, 2, 2)]
    assert "4 runs" in capsys.readouterr().out


class _NoPool:
    def __init__(self, *args, **kwargs):
        raise AssertionError("--workers 1 must run in this process, not start a process pool")


def test_cli_one_worker_runs_in_process(tmp_path, monkeypatch):
    monkeypatch.setattr(sweeps, "POOL_THRESHOLD", 0)          # every sweep would start its own pool
    monkeypatch.setattr(sweeps._pool, "WorkerPool", _NoPool)
    f = tmp_path / "s.toml"
    f.write_text("[simulation]\nduration = 0.1\n")
    assert main(["sweep", str(f), "--grid", "controller.Gbar=0.001", "--workers", "1", "--quiet",
                 "--out", str(tmp_path / "o")]) == 0


@pytest.fixture(scope="module")
def small_table():
    sc = mr.Scenario().updated({"simulation.duration": 0.2})
    return mr.sweep(sc, {"controller.Gbar": [5e-4, 1e-3]}, seeds=2, progress=False)


def test_to_pandas_is_the_table(small_table):
    df = small_table.to_pandas()
    assert list(df.columns) == small_table.columns and len(df) == 4
    for c in small_table.columns:
        np.testing.assert_array_equal(df[c].to_numpy(), small_table.column(c), err_msg=c)   # NaN == NaN here


def test_reprs(small_table):
    assert repr(small_table) == f"<SweepTable 4 rows; grid controller.Gbar; {len(METRIC_KEYS)} metrics>"
    html = small_table._repr_html_()
    assert html.count("<tr") == 5 and "controller.Gbar" in html


def test_without_pandas_the_extra_is_named(small_table, monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"pip install 'mrcontrol\[tables\]'"):
        small_table.to_pandas()
    assert small_table._repr_html_() is None            # Jupyter falls back to the text repr
