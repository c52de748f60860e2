"""Sweeps under hostile input: per-axis and string grids in the CSV and the heat map, and the edges of
grids, seeds, tables and heat maps (each a correct result or a one-line MrcontrolError)."""

import csv
import io
import json
import math

import matplotlib
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.errors import MrcontrolError, ParameterError, UnknownKeyError
from mrcontrol.limits import MAX_MEMBERS
from mrcontrol.metrics import METRIC_KEYS
from mrcontrol.studies.sweep import SweepTable, heatmap, sweep, write_sweep

matplotlib.use("Agg")

SHORT = {"simulation.duration": 0.06}


@pytest.fixture(scope="module")
def sc():
    return mr.Scenario().updated(SHORT)


@pytest.fixture(scope="module")
def inclined():
    # the README's 2-axis scenario; its gains are per axis
    path = __file__.rsplit("tests", 1)[0] + "examples/scenarios/inclined-2d.toml"
    return mr.load_scenario(path).updated(SHORT)


@pytest.fixture(scope="module")
def per_axis(inclined):
    return sweep(inclined, grid={"controller.Kp": [[100.0, 100.0], [200.0, 150.0]],
                                 "sensor.noise": ["gaussian", "uniform"]})


def test_a_per_axis_grid_csv_has_the_headers_cell_count_in_every_row(per_axis):
    rows = list(csv.reader(io.StringIO(per_axis.to_csv())))
    assert {len(r) for r in rows} == {len(per_axis.columns)}
    header, first = rows[0], dict(zip(rows[0], rows[1]))
    assert header == per_axis.columns
    assert json.loads(first["controller.Kp"]) == [100.0, 100.0]
    assert first["sensor.noise"] == "gaussian" and float(first["rms_u"]) == per_axis[0]["rms_u"]


def test_pandas_reads_a_per_axis_grid_csv_into_the_right_columns(per_axis):
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(io.StringIO(per_axis.to_csv()))
    assert list(df.columns) == per_axis.columns
    assert df["controller.Kp"].map(json.loads).tolist() == [r["controller.Kp"] for r in per_axis]
    assert df["peak_abs_error_mm"].tolist() == per_axis.column("peak_abs_error_mm").tolist()


@pytest.mark.parametrize("value, cell", [
    ("a,b", '"a,b"'), ('say "hi"', '"say ""hi"""'), (float("nan"), ""), (True, "true"),
    ([1.0, float("nan")], '"[1.0, null]"'), (0.1, "0.1"),
])
def test_a_csv_cell_is_quoted_or_encoded_so_the_row_keeps_its_cells(value, cell):
    text = SweepTable([{"k": value, "m": 1.0}], ["k", "m"]).to_csv()
    assert text.splitlines()[1] == f"{cell},1.0"
    assert len(next(csv.reader(io.StringIO(text.splitlines()[1])))) == 2


def _labels(axis):
    return [t.get_text() for t in axis.get_ticklabels()]


def test_a_heat_map_of_a_per_axis_and_a_string_key_labels_each_category(per_axis):
    fig = heatmap(per_axis, "controller.Kp", "sensor.noise", mark=([200.0, 150.0], "uniform"))
    ax = fig.axes[0]
    assert _labels(ax.xaxis) == ["[100, 100]", "[200, 150]"]
    assert _labels(ax.yaxis) == ["gaussian", "uniform"]
    star = [line for line in ax.lines if line.get_marker() == "*"][0]
    assert (star.get_xdata()[0], star.get_ydata()[0]) == (1, 1)
    assert star.get_label() == "your scenario's Kp and sensor.noise"      # not the thesis's: Kp per axis
    assert ax.get_xlabel() == "controller.Kp (1/s²)"


def test_a_heat_map_over_filter_placements_has_a_column_per_placement(sc):
    table = sweep(sc, grid={"filter.placement": list(mr.PLACEMENTS), "controller.Gbar": [5e-4, 1e-3]})
    fig = heatmap(table, "filter.placement", "controller.Gbar", mark=("none", 1e-3))
    ax = fig.axes[0]
    assert _labels(ax.xaxis) == list(mr.PLACEMENTS)
    Z = ax.collections[0].get_array().reshape(2, len(mr.PLACEMENTS))
    for r in table:
        j, i = mr.PLACEMENTS.index(r["filter.placement"]), [5e-4, 1e-3].index(r["controller.Gbar"])
        assert Z[i, j] == r["peak_abs_error_mm"] or r["diverged"]


def test_a_mark_off_a_categorical_grid_is_named_in_the_legend(per_axis):
    fig = heatmap(per_axis, "controller.Kp", "sensor.noise", mark=([100.0, 100.0], "none"))
    assert _legend_texts(fig)[0] == ("your scenario's Kp and sensor.noise, not on the grid:\n"
                                     "controller.Kp = [100, 100], sensor.noise = none")


def test_write_sweep_draws_the_heat_map_of_a_string_grid(per_axis, tmp_path):
    write_sweep(per_axis, tmp_path, mark=([100.0, 100.0], "gaussian"))
    assert (tmp_path / "heatmap.png").stat().st_size > 0
    assert len(list(csv.reader(open(tmp_path / "sweep.csv")))) == len(per_axis) + 1


@pytest.fixture(scope="module")
def numeric(sc):
    return sweep(sc, grid={"controller.Gbar": [1e-3, 2e-3], "controller.Ktsm": [100.0, 120.0]})


@pytest.mark.parametrize("kwargs, message", [
    ({"x": "controller.Gbar", "y": "controller.Gbar"}, r"heatmap x = y = 'controller.Gbar': give two different"),
    ({"metric": "nope"}, r"heatmap metric = 'nope': must be one of error_min_mm, "),
    ({"y": "seed"}, r"heatmap y = 'seed': not a swept key of the table; its keys are controller.Gbar, controller.Ktsm"),
    ({"x": "controller.Kd"}, r"heatmap x = 'controller.Kd': not a swept key"),
    ({"mark": 0.001}, r"heatmap mark = 0.001: must be a pair \(x value, y value\)"),
])
def test_a_heat_map_of_meaningless_arguments_is_refused(numeric, kwargs, message):
    args = {"x": "controller.Gbar", "y": "controller.Ktsm", **kwargs}
    with pytest.raises(ParameterError, match=message):
        heatmap(numeric, **args)


def test_a_heat_map_of_something_else_than_a_table_is_refused():
    with pytest.raises(ParameterError, match=r"table = \[\]: must be a SweepTable"):
        heatmap([], "a", "b")


def _with(table, values, diverged=False):
    rows = [dict(r, peak_abs_error_mm=v, diverged=diverged) for r, v in zip(table, values)]
    return SweepTable(rows, table.columns)


def test_a_heat_map_of_only_diverged_cells_draws_every_cell_marked(numeric):
    fig = heatmap(_with(numeric, [math.nan] * 4, diverged=True), "controller.Gbar", "controller.Ktsm")
    assert sorted(t.get_text() for t in fig.axes[0].texts) == ["D"] * 4


def test_infinite_cells_are_drawn_beyond_the_scale_and_labelled(numeric):
    fig = heatmap(_with(numeric, [math.inf, -math.inf, 0.3, 0.5]), "controller.Gbar", "controller.Ktsm")
    ax = fig.axes[0]
    assert sorted(t.get_text() for t in ax.texts) == ["-inf", "inf"]
    norm = ax.collections[0].norm
    assert (norm.vmin, norm.vmax) == (0.3, 0.5)


@pytest.mark.parametrize("gbar, ktsm", [(1e-3, 120.0), (1e-3, -5.0), (1e-3, 0.0)])
def test_a_heat_map_of_one_value_per_axis_has_one_cell_around_it(sc, gbar, ktsm):
    table = SweepTable([{"controller.Gbar": gbar, "controller.Ktsm": ktsm, "seed": 0,
                         **{k: 0.1 if k not in ("wall_contact", "diverged") else False for k in METRIC_KEYS}}],
                       ["controller.Gbar", "controller.Ktsm", "seed", *METRIC_KEYS])
    ax = heatmap(table, "controller.Gbar", "controller.Ktsm", mark=(gbar, ktsm)).axes[0]
    lo, hi = sorted(ax.get_ylim())
    assert lo < ktsm < hi


def _legend_texts(fig):
    # the heat map's legend is the figure's, below the map, off its cells
    (legend,) = fig.legends
    return [t.get_text() for t in legend.get_texts()]


def test_the_scenarios_point_on_a_numeric_map_is_labelled_as_such(numeric):
    fig = heatmap(numeric, "controller.Gbar", "controller.Ktsm", mark=(1e-3, 120.0))
    assert _legend_texts(fig)[0] == "the thesis's Gbar and Ktsm"           # the thesis's defaults


def test_a_point_off_a_numeric_grid_is_named_not_drawn_far_away(numeric):
    fig = heatmap(numeric, "controller.Gbar", "controller.Ktsm", mark=(1e-3, 300.0))
    assert fig.axes[0].get_ylim()[1] < 300.0
    assert _legend_texts(fig)[0] == ("your scenario's Gbar and Ktsm, not on the grid:\n"
                                     "controller.Gbar = 0.001, controller.Ktsm = 300")


@pytest.mark.parametrize("grid, seeds, error, message", [
    ({"controller.Gbar": [1e-3, 1e-3]}, None, ParameterError, r"the value 0.001 appears more than once"),
    ({"simulation.seed": [1, 1.0]}, None, ParameterError, r"appears more than once"),
    ({"controller.Gbar": [math.nan]}, None, ParameterError, r"controller.Gbar = nan: must be finite"),
    ({"controller.Gbr": [1e-3]}, None, UnknownKeyError, r"grid controller.Gbr: unknown scenario key"),
    ({"filter.time_constant": [0.01, 0.02]}, None, ParameterError,
     r"grid filter.time_constant: no member's loop reads it \(filter.placement = none\); it is read with "
     r"filter.placement = feedback or command"),
    ({"filter.process_noise": [1.0]}, None, ParameterError, r"read with filter.placement = kalman or observer"),
    ({"controller.Gbar": [1e-3]}, 0, ParameterError, r"seeds = 0: must be"),
    ({"controller.Gbar": [1e-3]}, [], ParameterError, r"seeds = \[\]: must be a non-empty list"),
    ({"controller.Gbar": list(range(1, 1002))}, 1000, ParameterError,
     rf"1001 grid values × 1000 seed\(s\) = 1001000 members; at most {MAX_MEMBERS}"),
    ({"sensor.noise": "gaussian"}, None, ParameterError, r"must be a non-empty list of values"),
])
def test_a_meaningless_grid_is_refused_before_anything_runs(sc, grid, seeds, error, message):
    with pytest.raises(error, match=message):
        sweep(sc, grid=grid, seeds=seeds)


def _matches_simulate(table, base, keys):
    for row in table:
        _, m, _ = mr.simulate(base.updated({**{k: row[k] for k in keys}, "simulation.seed": row["seed"]}))
        assert all(m[k] == row[k] or (m[k] != m[k] and row[k] != row[k]) for k in METRIC_KEYS), row


def test_a_grid_over_the_duration_runs_each_member_its_own_length(sc):
    table = sweep(sc, grid={"simulation.duration": [0.04, 0.1], "controller.Gbar": [1e-3, 0.02]})
    _matches_simulate(table, sc, ["simulation.duration", "controller.Gbar"])


def test_a_grid_over_placements_and_a_filter_setting_gives_each_member_its_own_run(sc):
    noisy = sc.updated({"sensor.noise": "uniform", "sensor.amplitude": 1e-4})
    grid = {"filter.placement": ["none", "feedback", "kalman"], "filter.time_constant": [0.01, 0.02]}
    table = sweep(noisy, grid=grid, seeds=2)
    _matches_simulate(table, noisy, list(grid))


def test_a_grid_of_one_value_is_one_member(sc):
    table = sweep(sc, grid={"controller.Gbar": [2e-3]})
    assert len(table) == 1 and table[0]["controller.Gbar"] == 2e-3


@pytest.mark.parametrize("index, error, message", [
    (4, IndexError, r"SweepTable\[4\]: out of range; the table has 4 row\(s\), 0 to 3"),
    (-5, IndexError, r"SweepTable\[-5\]: out of range"),
    ("rms_u", ParameterError, r"a row index must be an integer; a column is table.column\(name\)"),
    (1.0, ParameterError, r"SweepTable\[1.0\]: a row index must be an integer"),
])
def test_a_row_index_past_the_table_or_of_another_kind_is_refused(numeric, index, error, message):
    with pytest.raises(error, match=message) as info:
        numeric[index]
    assert isinstance(info.value, MrcontrolError)


def test_rows_count_from_either_end_and_slices_give_lists(numeric):
    assert numeric[-1] is numeric.rows[3] and numeric[np.int64(0)] is numeric.rows[0]
    assert numeric[1:3] == numeric.rows[1:3]


def test_an_unknown_column_is_refused_by_name(numeric):
    with pytest.raises(UnknownKeyError, match=r"column 'nope': not in the table; columns are controller.Gbar"):
        numeric.column("nope")


def _same_rows(a, b):
    return len(a) == len(b) and all(
        r.keys() == q.keys() and all(r[k] == q[k] or (r[k] != r[k] and q[k] != q[k]) for k in r) for r, q in zip(a, b))


def test_records_and_pandas_hold_the_same_rows(numeric):
    pytest.importorskip("pandas")
    assert _same_rows(numeric.to_records(), numeric.rows) and numeric.to_records()[0] is not numeric.rows[0]
    assert _same_rows(numeric.to_pandas().to_dict("records"), numeric.rows)


def test_a_heat_maps_user_text_is_drawn_as_written():
    # Before: a title or mark label with a $ pair was parsed as mathtext (a ParseSyntaxException on draw).
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sc = mr.Scenario().updated({"simulation.duration": 0.02})
    table = mr.sweep(sc, {"controller.Gbar": [5e-4, 1e-3], "sensor.noise": ["gaussian", "uniform"]})
    fig = mr.studies.sweep.heatmap(table, "controller.Gbar", "sensor.noise", title="run $\\frac$ 1",
                                   mark=(1e-3, "uniform"), mark_label="my $x^2$ point")
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.get_title().replace("\\$", "$") == "run $\\frac$ 1"
    assert [t.replace("\\$", "$") for t in _legend_texts(fig)][0] == "my $x^2$ point"
    plt.close(fig)
