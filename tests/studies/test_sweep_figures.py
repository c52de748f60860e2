"""The sweep's pictures: one key a line plot, two a heat map, three or more small multiples; each
readable (tests/figcheck.py), its legend off the data, its labels human, its mark named for what it is."""

import math

import matplotlib
import numpy as np
import pytest
from figcheck import assert_readable

import mrcontrol as mr
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError
from mrcontrol.metrics import METRIC_KEYS, METRIC_LABELS
from mrcontrol.studies.sweep import SweepTable, heatmap, heatmap_grid, lineplot, sweep, write_sweep

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SC = mr.Scenario().updated({"simulation.duration": 0.3, "sensor.noise": "uniform"})
GBAR = [0.0005, 0.001, 0.002, 0.003]
KTSM = [0.0, 120.0, 240.0]
KP = [50.0, 100.0, 200.0]


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def one():
    return sweep(SC, {"controller.Gbar": GBAR}, seeds=2)


@pytest.fixture(scope="module")
def two():
    return sweep(SC, {"controller.Gbar": GBAR, "controller.Ktsm": KTSM}, seeds=2)


@pytest.fixture(scope="module")
def three():
    return sweep(SC, {"controller.Gbar": GBAR[:3], "controller.Ktsm": KTSM, "controller.Kp": KP}, seeds=2)


def _legend_texts(fig):
    (legend,) = fig.legends
    return [t.get_text() for t in legend.get_texts()]


def _table(values, key="controller.Gbar", wall=None, diverged=None):
    """A table of one member per (x value, seed): peak |e| from ``values`` {x: [per seed]}."""
    rows = []
    for x, per_seed in values.items():
        for s, v in enumerate(per_seed):
            rows.append({key: x, "seed": s, **{k: 0.0 for k in METRIC_KEYS}, "peak_abs_error_mm": v,
                         "wall_contact": bool(wall and x in wall), "diverged": bool(diverged and x in diverged)})
    return SweepTable(rows, [key, "seed", *METRIC_KEYS])


def test_every_metric_has_a_human_label_with_its_unit():
    assert set(METRIC_LABELS) == set(METRIC_KEYS)
    assert METRIC_LABELS["peak_abs_error_mm"] == "peak |e| (mm)"
    assert METRIC_LABELS["max_abs_u"] == "max |u| (T/m)"
    assert not [label for label in METRIC_LABELS.values() if "_" in label]     # no raw key shown


# -- one key: a line plot -------------------------------------------------------------------------------

def test_one_key_line_plot_is_readable_with_median_band_wall_and_the_thesis_gain(one):
    fig = lineplot(one, "controller.Gbar", mark=1e-3, scenario=SC)
    assert_readable(fig)
    ax = fig.axes[0]
    median = [line for line in ax.lines if line.get_label() == "median"][0]
    np.testing.assert_array_equal(median.get_xdata(), GBAR)
    expected = [np.median([r["peak_abs_error_mm"] for r in one if r["controller.Gbar"] == g]) for g in GBAR]
    np.testing.assert_allclose(median.get_ydata(), expected, rtol=1e-12)
    texts = _legend_texts(fig)
    assert "min–max over 2 seeds" in texts and "wall, R − r = 0.7 mm" in texts
    assert "the thesis's Gbar = 0.001" in texts
    wall = [line for line in ax.lines if line.get_label().startswith("wall")][0]
    assert wall.get_ydata()[0] == pytest.approx(0.7)
    assert ax.get_ylabel() == "peak |e| (mm)" and ax.get_xlabel() == "controller.Gbar [(T/m)/(m/s²)]"


@pytest.mark.parametrize("seeds, band, lo, hi", [
    (3, "min–max over 3 seeds", 1.0, 3.0),           # a few seeds: their range
    (11, "5–95 % over 11 seeds", 1.5, 10.5),         # ten or more: their 5-95 % (numpy's linear)
])
def test_the_band_says_what_it_is(seeds, band, lo, hi):
    per_seed = list(np.arange(1.0, seeds + 1.0))
    fig = lineplot(_table({1e-3: per_seed, 2e-3: per_seed}), "controller.Gbar")
    assert band in _legend_texts(fig)
    poly = fig.axes[0].collections[0].get_paths()[0].vertices
    assert poly[:, 1].min() == pytest.approx(lo) and poly[:, 1].max() == pytest.approx(hi)


def test_a_line_plot_marks_wall_contact_and_divergence_by_point():
    table = _table({1e-3: [0.2, 0.3], 2e-3: [0.8, 0.9], 3e-3: [20.0, 30.0]}, wall={2e-3, 3e-3}, diverged={3e-3})
    fig = lineplot(table, "controller.Gbar")
    assert_readable(fig)
    marks = {line.get_label(): list(line.get_xdata()) for line in fig.axes[0].lines}
    assert marks["a seed touched the wall"] == [2e-3] and marks["a seed diverged"] == [3e-3]


def test_points_with_no_finite_median_are_marked_at_the_top_and_in_the_legend():
    table = _table({1e-3: [math.nan, math.nan], 2e-3: [math.nan, math.nan]}, diverged={1e-3, 2e-3})
    fig = lineplot(table, "controller.Gbar")
    assert_readable(fig)
    ax = fig.axes[0]
    assert [(t.get_text(), t.get_position()[0]) for t in ax.texts] == [("D", 1e-3), ("D", 2e-3)]
    assert "a seed diverged" in _legend_texts(fig)
    lo, hi = ax.get_xlim()
    assert lo < 1e-3 and 2e-3 < hi                         # the grid's span, not matplotlib's (0, 1)


def test_the_wall_follows_a_swept_vessel_radius():
    table = sweep(SC, {"vessel.radius": [0.8e-3, 1e-3, 1.5e-3]}, seeds=2)
    fig = lineplot(table, "vessel.radius", mark=1e-3, scenario=SC)
    assert_readable(fig)
    wall = [line for line in fig.axes[0].lines if line.get_label() == "wall, R − r (mm)"][0]
    np.testing.assert_allclose(wall.get_ydata(), [0.5, 0.7, 1.2], rtol=1e-12)


def test_a_string_key_is_a_category_with_the_users_value_marked():
    table = sweep(SC, {"sensor.noise": ["none", "gaussian", "uniform"]}, seeds=2)
    fig = lineplot(table, "sensor.noise", mark="uniform", scenario=SC)
    assert_readable(fig)
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["none", "gaussian", "uniform"]
    assert "your scenario's sensor.noise = uniform" in _legend_texts(fig)      # the thesis's is gaussian


# -- two keys: a heat map -------------------------------------------------------------------------------

def test_two_key_heat_map_is_readable_its_legend_below_the_cells(two):
    fig = heatmap(two, "controller.Gbar", "controller.Ktsm", mark=(1e-3, 120.0))
    assert_readable(fig)
    ax, bar = fig.axes
    fig.canvas.draw()
    legend = fig.legends[0].get_window_extent()
    assert legend.y1 < ax.get_tightbbox().y0 + 1                        # under the axes and their labels
    assert bar.get_ylabel() == "median peak |e| (mm)"
    assert "median over 2 seeds" in ax.get_title() and "peak_abs_error_mm" not in ax.get_title()
    texts = _legend_texts(fig)
    assert texts[0] == "the thesis's Gbar and Ktsm"
    assert ("a seed touched the wall" in texts) == any("W" == t.get_text() for t in ax.texts)


@pytest.mark.parametrize("gbar, ktsm, label", [
    (1e-3, 120.0, "the thesis's Gbar and Ktsm"),          # the thesis's defaults
    (2e-3, 120.0, "your scenario's Gbar and Ktsm"),       # another point
])
def test_the_star_says_whose_gains_it_marks(two, gbar, ktsm, label):
    fig = heatmap(two, "controller.Gbar", "controller.Ktsm", mark=(gbar, ktsm))
    star = [line for line in fig.axes[0].lines if line.get_marker() == "*"][0]
    # Gbar unevenly spaced: one equal cell per value, at its index; Ktsm evenly: at its value
    assert (star.get_label(), star.get_xdata()[0], star.get_ydata()[0]) == (label, GBAR.index(gbar), ktsm)


def test_diverged_and_wall_cells_are_explained_in_the_legend():
    sc = SC.updated({"simulation.duration": 0.2})
    table = sweep(sc, {"controller.Gbar": [5e-4, 1e-3, 0.05], "controller.Ktsm": [0.0, 1e6]}, seeds=2)
    fig = heatmap(table, "controller.Gbar", "controller.Ktsm", mark=(1.2e-3, 120.0))
    assert_readable(fig)
    letters = sorted({t.get_text() for t in fig.axes[0].texts})
    assert letters == ["D", "W"]
    texts = _legend_texts(fig)
    assert texts[1:] == ["a seed touched the wall", "a seed diverged (grey)"]
    assert texts[0].startswith("your scenario's Gbar and Ktsm, not on the grid:")


def test_a_log_colour_bar_has_plain_ticks():
    rows = [{"controller.Gbar": g, "controller.Ktsm": k, "seed": 0, **{m: 0.0 for m in METRIC_KEYS},
             "peak_abs_error_mm": v, "wall_contact": False, "diverged": False}
            for (g, k), v in zip([(1e-3, 0.0), (1e-3, 1.0), (2e-3, 0.0), (2e-3, 1.0)], [0.3, 1.0, 5.0, 30.0])]
    fig = heatmap(SweepTable(rows, ["controller.Gbar", "controller.Ktsm", "seed", *METRIC_KEYS]),
                  "controller.Gbar", "controller.Ktsm")
    assert_readable(fig)
    fig.canvas.draw()
    bar = fig.axes[1].yaxis
    lo, hi = bar.get_view_interval()
    ticks = [t.label1.get_text() for t in bar.get_major_ticks() if lo <= t.get_loc() <= hi]
    assert ticks == ["0.3", "0.5", "1", "2", "3", "5", "10", "20", "30"]       # 1-2-3-5 per decade: the bar is tall


# -- three keys: small multiples ------------------------------------------------------------------------

def test_three_key_small_multiples_are_readable_one_panel_per_value(three):
    mark = {"controller.Gbar": 1e-3, "controller.Ktsm": 120.0, "controller.Kp": 100.0}
    fig = heatmap_grid(three, "controller.Gbar", "controller.Ktsm", mark=mark)
    assert_readable(fig)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == [f"controller.Kp = {kp:g}" for kp in KP]
    stars = [(i, line) for i, ax in enumerate(panels) for line in ax.lines if line.get_marker() == "*"]
    # in the Kp = 100 panel, in the Gbar = 0.001 column (uneven values: a cell per value) and at Ktsm = 120
    assert [(i, line.get_xdata()[0], line.get_ydata()[0]) for i, line in stars] == [(1, 1, 120.0)]
    norms = {(ax.collections[0].norm.vmin, ax.collections[0].norm.vmax) for ax in panels}
    assert len(norms) == 1                                                   # one colour scale
    assert _legend_texts(fig)[0] == "the thesis's Gbar, Ktsm and Kp"
    assert fig.axes[-1].get_ylabel() == "median peak |e| (mm)"


def test_small_multiples_past_the_cap_say_how_many_are_left_out():
    table = sweep(SC.updated({"simulation.duration": 0.1}), {"controller.Gbar": [5e-4, 1e-3], "controller.Ktsm":
                  [0.0, 120.0], "controller.Kp": [50.0, 100.0, 200.0], "controller.Kd": [10.0, 20.0]})
    fig = heatmap_grid(table, "controller.Gbar", "controller.Ktsm", max_panels=4,
                       mark={"controller.Gbar": 1e-3, "controller.Ktsm": 120.0, "controller.Kp": 200.0,
                             "controller.Kd": 20.0})
    assert_readable(fig)
    assert sum(ax.get_visible() and bool(ax.get_title()) for ax in fig.axes) == 4
    assert fig.get_suptitle().endswith("(the first 4 of 6 panels)")
    assert _legend_texts(fig)[0] == ("your scenario's Gbar, Ktsm, Kp and Kd, not in a panel shown:\n"
                                     "controller.Kp = 200, controller.Kd = 20")


# -- write_sweep: which picture, and saying so ------------------------------------------------------------

@pytest.mark.parametrize("grid, figure, message", [
    ({}, None, "no grid key, so no picture (the seeds' metrics are in sweep.csv)"),
    ({"controller.Gbar": GBAR[:2]}, "lineplot.png", "one grid key: line plot of the median peak |e| against "
                                                    "controller.Gbar"),
    ({"controller.Gbar": GBAR[:2], "controller.Ktsm": KTSM[:2]}, "heatmap.png",
     "two grid keys: heat map of the median peak |e| over controller.Gbar × controller.Ktsm"),
    ({"controller.Gbar": GBAR[:2], "controller.Ktsm": KTSM[:2], "controller.Kp": KP[:2]}, "heatmaps.png",
     "3 grid keys: heat maps of the median peak |e| over controller.Gbar × controller.Ktsm, one panel per value "
     "of controller.Kp (2 panels)"),
])
def test_write_sweep_draws_the_picture_of_its_grid_and_names_it(tmp_path, grid, figure, message):
    table = sweep(SC.updated({"simulation.duration": 0.1}), grid, seeds=2)
    written = write_sweep(table, tmp_path, scenario=SC)
    assert written["figure"] == figure and written["message"] == message
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(written["files"])
    if figure:
        assert (tmp_path / figure).stat().st_size > 10_000


def test_the_cli_draws_a_line_plot_for_one_key(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[simulation]\nduration = 0.1\n")
    assert main(["sweep", str(f), "--grid", "controller.Gbar=0.0005:0.001:2", "--seeds", "2", "--quiet",
                        "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "lineplot.png").stat().st_size > 10_000


@pytest.mark.parametrize("call, message", [
    (lambda t2, t3: lineplot(t2, "controller.Gbar"), r"lineplot: the table sweeps controller.Gbar, "
                                                     r"controller.Ktsm; a line plot is of a sweep over x"),
    (lambda t2, t3: lineplot(t2, "controller.Kp"), r"lineplot x = 'controller.Kp': not a swept key"),
    (lambda t2, t3: lineplot(t2, "controller.Gbar", metric="nope"), r"lineplot metric = 'nope': must be one of"),
    (lambda t2, t3: heatmap_grid(t2, "controller.Gbar", "controller.Ktsm"),
     r"heatmap_grid: the table sweeps 2 key\(s\) \(controller.Gbar, controller.Ktsm\); small multiples need three"),
    (lambda t2, t3: heatmap_grid(t3, "controller.Gbar", "controller.Ktsm", max_panels=0),
     r"heatmap_grid max_panels = 0: must be >= 1 and <= 100"),
    (lambda t2, t3: heatmap_grid(t3, "controller.Gbar", "controller.Ktsm", mark=(1e-3, 120.0, 100.0)),
     r"heatmap_grid mark = \(0.001, 120.0, 100.0\): must be a dict of every swept key"),
    (lambda t2, t3: write_sweep(t2, "unused", mark=(1e-3,)),
     r"write_sweep mark = \(0.001,\): must hold one value per swept key \(controller.Gbar, controller.Ktsm\)"),
])
def test_meaningless_picture_arguments_are_refused(two, three, call, message):
    with pytest.raises(ParameterError, match=message):
        call(two, three)


def test_a_users_axes_get_the_legend_under_them(two):
    fig, ax = plt.subplots(figsize=(8, 7), constrained_layout=True)
    assert heatmap(two, "controller.Gbar", "controller.Ktsm", mark=(1e-3, 120.0), ax=ax) is fig
    assert not fig.legends and ax.get_legend() is not None
    assert_readable(fig)



@pytest.mark.parametrize(("grids", "picture", "said"), [
    (["controller.Gbar=0.0005:0.002:2"], "lineplot.png", "one grid key: line plot of the median peak |e| against "
                                                         "controller.Gbar"),
    (["controller.Gbar=0.0005:0.002:2", "controller.Ktsm=0:400:2", "controller.Kp=50:150:2"], "heatmaps.png",
     "3 grid keys: heat maps of the median peak |e| over controller.Gbar × controller.Ktsm, one panel per "
     "value of controller.Kp (2 panels)"),
])
def test_the_cli_names_the_picture_it_drew_and_why(tmp_path, capsys, grids, picture, said):
    from mrcontrol.cli import main
    (tmp_path / "s.toml").write_text("[simulation]\nduration = 0.1\n")
    args = ["sweep", str(tmp_path / "s.toml"), "--quiet", "--out", str(tmp_path / "o")]
    for g in grids:
        args += ["--grid", g]
    assert main(args) == 0
    line = capsys.readouterr().out.strip()
    assert line.endswith(f"; {said} -> {tmp_path / 'o' / picture}") and (tmp_path / "o" / picture).is_file()
