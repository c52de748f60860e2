"""The pictures of compare-filters and of the frontier, as a reader sees them: no clipped or overlapping
text, no legend on the data, plain numbers on the log axes, the overall Pareto points marked apart.

The figures are drawn from hand-made results with the numbers of real runs (``mrcontrol compare-filters
--settings tuned``, 50 seeds; ``mrcontrol compare-filters --frontier --tuning-seeds 3 --budget 10``), so
the tests simulate nothing; one test also draws a short simulated run."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
from figcheck import assert_readable, problems  # noqa: E402

from mrcontrol.errors import ParameterError  # noqa: E402
from mrcontrol.plotting import plain_log_axis  # noqa: E402
from mrcontrol.presets import NOISE_SCENARIO  # noqa: E402
from mrcontrol.studies import frontier as fr  # noqa: E402
from mrcontrol.studies.filter_comparison import compare_filters, plot_comparison  # noqa: E402
from mrcontrol.studies.frontier import plot_frontier  # noqa: E402

# placement, source, TV median [p5, p95] (T/m), peak median [p5, p95] (mm): --settings tuned, seeds 0-49
COMPARISON = [
    ("none", "thesis Fig. 3-12b", (22.21, 21.63, 22.62), (0.6814, 0.52, 0.7857)),
    ("feedback", "thesis Fig. 3-15a", (9.596, 9.584, 9.738), (6.788, 6.2, 7.290)),
    ("command", "thesis Fig. 3-15b", (5.846, 5.694, 6.021), (3.907, 3.8, 4.011)),
    ("velocity", "thesis Fig. 3-17a", (16.07, 15.74, 16.52), (2.180, 2.1, 2.232)),
    ("acceleration", "thesis Fig. 3-18c (Fig. 3-17b gains, best T_c = 0.005 s)", (21.54, 21.02, 21.91),
     (0.6463, 0.48, 0.7406)),
    ("kalman", "tuned (seeds 1000-1249): most TV cut with p95 peak < 0.7 mm", (15.44, 14.94, 16.09),
     (0.5075, 0.34, 0.6468)),
    ("observer", "tuned (grid on seeds 1000-1039, chosen on 2000-2199): observer, model-free start",
     (2.578, 2.470, 2.690), (0.4093, 0.33, 0.5025)),
]

# label, kind, placement, cap (mm), median TV (T/m), p95 peak (mm), wall-contact fraction, which set
# (points with the same number are one set): a frontier run, 3 tuning and 200 held-out seeds, budget 10
FRONTIER = [
    ("none cap 0.45 mm", "tuned", "none", 0.45, 64.01, 0.5367, 0.0, 0),
    ("none cap 0.55 mm", "tuned", "none", 0.55, 64.01, 0.5367, 0.0, 0),
    ("none cap 0.65 mm", "tuned", "none", 0.65, 43.75, 0.5568, 0.0, 1),
    ("none cap 0.75 mm", "tuned", "none", 0.75, 23.32, 0.764, 0.23, 2),
    ("feedback cap 0.45 mm", "tuned", "feedback", 0.45, 41.65, 0.7461, 0.235, 3),
    ("feedback cap 0.55 mm", "tuned", "feedback", 0.55, 41.65, 0.7461, 0.235, 3),
    ("feedback cap 0.65 mm", "tuned", "feedback", 0.65, 41.65, 0.7461, 0.235, 3),
    ("feedback cap 0.75 mm", "tuned", "feedback", 0.75, 41.65, 0.7461, 0.235, 3),
    ("command cap 0.45 mm", "tuned", "command", 0.45, 49.19, 0.555, 0.0, 4),
    ("command cap 0.55 mm", "tuned", "command", 0.55, 30.96, 0.6568, 0.0, 5),
    ("command cap 0.65 mm", "tuned", "command", 0.65, 30.96, 0.6568, 0.0, 5),
    ("command cap 0.75 mm", "tuned", "command", 0.75, 30.96, 0.6568, 0.0, 5),
    ("velocity cap 0.45 mm", "tuned", "velocity", 0.45, 40.97, 0.9095, 0.35, 6),
    ("velocity cap 0.55 mm", "tuned", "velocity", 0.55, 40.97, 0.9095, 0.35, 6),
    ("velocity cap 0.65 mm", "tuned", "velocity", 0.65, 40.97, 0.9095, 0.35, 6),
    ("velocity cap 0.75 mm", "tuned", "velocity", 0.75, 40.97, 0.9095, 0.35, 6),
    ("acceleration cap 0.45 mm", "tuned", "acceleration", 0.45, 39.67, 0.7428, 0.135, 7),
    ("acceleration cap 0.55 mm", "tuned", "acceleration", 0.55, 39.67, 0.7428, 0.135, 7),
    ("acceleration cap 0.65 mm", "tuned", "acceleration", 0.65, 39.67, 0.7428, 0.135, 7),
    ("acceleration cap 0.75 mm", "tuned", "acceleration", 0.75, 39.67, 0.7428, 0.135, 7),
    ("kalman cap 0.45 mm", "tuned", "kalman", 0.45, 41.99, 0.522, 0.0, 8),
    ("kalman cap 0.55 mm", "tuned", "kalman", 0.55, 41.99, 0.522, 0.0, 8),
    ("kalman cap 0.65 mm", "tuned", "kalman", 0.65, 41.99, 0.522, 0.0, 8),
    ("kalman cap 0.75 mm", "tuned", "kalman", 0.75, 19.36, 0.7532, 0.175, 9),
    ("observer cap 0.45 mm", "tuned", "observer", 0.45, 11.07, 0.5115, 0.0, 10),
    ("observer cap 0.55 mm", "tuned", "observer", 0.55, 1.937, 0.4703, 0.0, 11),
    ("observer cap 0.65 mm", "tuned", "observer", 0.65, 1.937, 0.4703, 0.0, 11),
    ("observer cap 0.75 mm", "tuned", "observer", 0.75, 1.937, 0.4703, 0.0, 11),
    ("baseline (Fig. 3-12b)", "baseline", "none", None, 22.17, 0.7821, 0.345, 12),
    ("thesis feedback (Fig. 3-15a)", "thesis", "feedback", None, 9.597, 7.272, 1.0, 13),
    ("thesis command (Fig. 3-15b)", "thesis", "command", None, 5.829, 3.99, 1.0, 14),
    ("thesis velocity (Fig. 3-17a)", "thesis", "velocity", None, 16.19, 2.221, 1.0, 15),
    ("thesis acceleration (Fig. 3-18c)", "thesis", "acceleration", None, 21.59, 0.7628, 0.21, 16),
]


def _summary(median, p5, p95):
    return {"median": median, "p5": p5, "p95": p95}


def comparison_result(rows=COMPARISON, label="thesis noise case (Fig. 3-12b gains)"):
    """A :func:`compare_filters`-shaped result with the given rows (only what the plot reads)."""
    placements = {p: {"source": src, "u_total_variation": _summary(*tv), "peak_abs_error_mm": _summary(*pk)}
                  for p, src, tv, pk in rows}
    goal = {"tv_ratio_at_least": 3.0, "p95_peak_below_mm": 0.7, "baseline": "placement none, thesis Fig. 3-12b",
            "baseline_tv_median": rows[0][2][0]}
    return {"scenario_label": label, "seeds": list(range(50)), "goal": goal, "placements": placements}


def frontier_result(rows=FRONTIER):
    """A :func:`frontier`-shaped result of ``rows``, its Pareto flags and fronts from ``frontier._rows``."""
    points, metrics = [], []
    for label, kind, placement, cap, tv, p95, wall, set_id in rows:
        points.append({"label": label, "kind": kind, "placement": placement, "cap_mm": cap, "source": label,
                       "settings": {"filter.placement": placement, "set": set_id}, "tuning": None})
        metrics.append({"median_u_total_variation": tv, "p95_peak_abs_error_mm": p95, "median_peak_abs_error_mm": p95,
                        "wall_contact_fraction": wall, "diverged_fraction": 0.0})
    pts, fronts, base = fr._rows(points, metrics)
    return {"points": pts, "fronts": fronts, "baseline": base, "tuning_seeds": [0, 1, 2],
            "held_out_seeds": list(range(1000, 1200)), "scenario_label": "thesis noise case (Fig. 3-12b gains)"}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _tick_texts(ax):
    return [t.get_text() for t in ax.get_xticklabels() + ax.get_yticklabels() if t.get_text()]


def test_comparison_figure_is_readable(tmp_path):
    """The issue's run: none and acceleration 3 % apart, long sources, log axes within about a decade."""
    fig = plot_comparison(comparison_result())
    assert_readable(fig)
    fig.savefig(tmp_path / "comparison.png", dpi=120)
    ax = fig.axes[0]
    fig.canvas.draw()
    assert {"3", "5", "10", "20"} <= set(_tick_texts(ax)) and {"0.5", "1", "2", "5"} <= set(_tick_texts(ax))
    legend = [t.get_text().replace("\n", " ") for t in ax.get_legend().get_texts()]   # long ones wrapped
    for p, src, _, _ in COMPARISON:
        assert f"{p} ({src})" in legend                   # each placement named once, in the legend
    assert not [t for t in ax.texts if t.get_text() in {p for p, *_ in COMPARISON}]   # no labels on the points


def test_comparison_figure_of_a_short_run_is_readable():
    r = compare_filters(NOISE_SCENARIO.updated({"simulation.duration": 0.3}), seeds=2, progress=False,
                        label="a file name long enough to need its own line in the title of the figure.toml")
    assert_readable(plot_comparison(r))


def test_frontier_figure_is_readable(tmp_path):
    """The issue's run: 33 points, many between 15 and 60 T/m, three caps on one observer set."""
    r = frontier_result()
    fig = plot_frontier(r)
    assert_readable(fig)
    fig.savefig(tmp_path / "frontier.png", dpi=120)
    top, bottom = fig.axes[:2]
    assert top.get_yscale() == "log" and bottom.get_ylabel() == "wall contact (%)"
    fig.canvas.draw()
    assert {"2", "5", "10", "20", "50"} <= set(_tick_texts(bottom))
    assert {"0.5", "1", "2", "5"} <= set(_tick_texts(top))
    # the overall Pareto points carry a black ring in both panels, named in the legend
    pareto = {(p["median_tv"], p["p95_peak_mm"]) for p in r["points"] if p["pareto"]}
    assert pareto == {(1.937, 0.4703)}
    rings = {(line.get_xdata()[0], line.get_ydata()[0]) for line in top.get_lines()
             if line.get_markerfacecolor() == "none" and line.get_markeredgecolor() == "k"}
    assert rings == pareto
    assert "Pareto-optimal over all placements" in [t.get_text() for t in fig.legends[0].get_texts()]


def test_frontier_figure_draws_into_two_given_axes():
    fig, axes = plt.subplots(2, 1, sharex=True, constrained_layout=True, figsize=(10, 8))
    assert plot_frontier(frontier_result(), ax=axes) is fig and axes[0].has_data() and axes[1].has_data()
    with pytest.raises(ParameterError, match="must be 2 matplotlib Axes"):
        plot_frontier(frontier_result(), ax=axes[0])


@pytest.mark.parametrize("lo, hi, expected", [
    (2.0, 70.0, ["2", "3", "5", "10", "20", "30", "50"]),            # 1.5 decades: 1, 2, 3, 5
    (0.3, 0.8, ["0.3", "0.4", "0.5", "0.6", "0.7", "0.8"]),           # under a decade: 1 to 9
    (1.0, 500.0, ["1", "2", "5", "10", "20", "50", "100", "200", "500"]),  # 2.7 decades: 1, 2, 5
    (0.01, 1000.0, ["0.01", "0.1", "1", "10", "100", "1000"]),       # 1, 2, 5 would touch: decades only
    (0.41, 0.49, [f"{v / 100:g}" for v in range(41, 50)]),          # no 1-9 tick twice: evenly spaced
])
def test_plain_log_ticks(lo, hi, expected):
    fig, ax = plt.subplots()
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    plain_log_axis(ax.xaxis)
    fig.canvas.draw()
    assert [t.get_text() for t in ax.get_xticklabels() if t.get_text()] == expected
    assert not problems(fig)
