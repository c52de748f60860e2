"""Thesis-style plots: error in mm, gradient in mT/m, the limit drawn; each draws into a user's Axes."""

import matplotlib
import numpy as np
import pytest
from figcheck import assert_readable

import mrcontrol as mr
from mrcontrol.errors import ParameterError
from mrcontrol.plotting import plot_error_and_gradient, plot_plane, plot_run, plot_trajectory_and_gradient
from mrcontrol.studies.filter_comparison import compare_filters, plot_comparison
from mrcontrol.studies.reproduce import figure_scenario
from mrcontrol.studies.sweep import heatmap, sweep

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402


@pytest.fixture(scope="module")
def runs():
    one = mr.simulate_batch([mr.Scenario().updated({"simulation.duration": 0.2, "actuator.u_max": 0.07})])
    plane = mr.simulate_batch([mr.Scenario().updated({"trajectory.preset": "thesis-2d", "simulation.duration": 0.2})])
    return one, plane


@pytest.mark.parametrize("func, n, kind", [
    (plot_error_and_gradient, 2, "error"),
    (plot_trajectory_and_gradient, 2, "trajectory"),
    (plot_plane, 3, "plane"),
])
def test_each_plot_draws_into_the_users_axes(runs, func, n, kind):
    result = runs[1] if kind == "plane" else runs[0]
    fig, axes = plt.subplots(2, n)                 # a bigger figure of the user's; the top row is drawn into
    assert func(result, ax=axes[0]) is fig
    assert all(a.has_data() for a in axes[0]) and not any(a.has_data() for a in axes[1])
    assert axes[0][-1].get_ylabel() == "field gradient (mT/m)"
    assert plot_run(result, kind=kind, ax=axes[1]) is fig and all(a.has_data() for a in axes[1])
    assert len(func(result).axes) == n                               # default: a figure of its own
    plt.close("all")


def test_the_limit_is_drawn_in_mT_per_m(runs):
    fig = plot_error_and_gradient(runs[0])
    levels = sorted(ln.get_ydata()[0] for ln in fig.axes[1].get_lines() if len(set(ln.get_ydata())) == 1)
    np.testing.assert_allclose(levels, [-70.0, 70.0])
    plt.close("all")


@pytest.mark.parametrize("ax, message", [
    ("not axes", "must be 2 matplotlib Axes"),
    ([None, None], "must be 2 matplotlib Axes"),
])
def test_a_wrong_ax_is_refused(runs, ax, message):
    with pytest.raises(ParameterError, match=message):
        plot_error_and_gradient(runs[0], ax=ax)
    fig, axes = plt.subplots(1, 3)
    with pytest.raises(ParameterError, match="must be 2 matplotlib Axes"):
        plot_error_and_gradient(runs[0], ax=axes)
    plt.close("all")


def test_an_unknown_kind_is_refused(runs):
    with pytest.raises(ParameterError, match="kind = 'bode': must be one of 'error', 'trajectory', 'plane'"):
        plot_run(runs[0], kind="bode")


def test_heatmap_and_comparison_draw_into_the_users_axes():
    sc = mr.Scenario().updated({"simulation.duration": 0.2})
    table = sweep(sc, {"controller.Gbar": [5e-4, 1e-3], "controller.Ktsm": [100.0, 120.0]}, progress=False)
    fig, (a, b) = plt.subplots(1, 2)
    assert heatmap(table, "controller.Gbar", "controller.Ktsm", ax=a) is fig and a.has_data()
    result = compare_filters(mr.Scenario().updated({"simulation.duration": 0.2, "sensor.noise": "uniform"}),
                             seeds=2, progress=False)
    assert plot_comparison(result, ax=b) is fig and b.has_data()
    plt.close("all")


def _moved(sc, n_axes):
    """``sc`` on ``n_axes`` axes: 10 mm along (1, …, 1) in 0.15 s, in a vessel along that direction."""
    end = [0.01 / np.sqrt(n_axes)] * n_axes
    return mr.scenario_from_dict({**sc.to_dict(), "simulation": {**sc.to_dict()["simulation"], "axes": None},
                                  "trajectory": {"start": [0.0] * n_axes,
                                                 "segments": [{"to": end, "duration": 0.15}]},
                                  "vessel": {**sc.to_dict()["vessel"], "direction": [1.0] * n_axes}})


@pytest.fixture(scope="module")
def axis_runs():
    """Runs on 1, 2 and 3 axes with u_max = 70 mT/m (the limit lines drawn), and a noise batch: 0.2 s, but
    on 2 axes the issue's example (examples/scenarios/inclined-2d.toml, Fig. 3-19 nominal, 1.5 s)."""
    sc = mr.Scenario().updated({"simulation.duration": 0.2, "actuator.u_max": 0.07})
    noisy = [sc.updated({"sensor.noise": "uniform", "sensor.amplitude": 1e-4, "simulation.seed": s})
             for s in range(3)]
    return {1: mr.simulate(sc), 2: mr.simulate(figure_scenario("3-19-nominal")), 3: mr.simulate(_moved(sc, 3)),
            "batch": mr.simulate_batch(noisy)}


def _limit_lines(ax):
    """The y values, mT/m, of the horizontal lines across ``ax`` (axhline: two points, one level)."""
    return [ln.get_ydata()[0] for ln in ax.get_lines() if len(ln.get_ydata()) == 2 and len(set(ln.get_ydata())) == 1]


@pytest.mark.parametrize("n, kind", [
    (1, "error"), (1, "trajectory"), (2, "error"), (2, "trajectory"), (2, "plane"), (3, "error"),
    (3, "trajectory"), ("batch", "error"),
])
def test_every_plot_is_readable_and_its_legends_lie_outside_the_axes(axis_runs, n, kind):
    fig = plot_run(axis_runs[n], title=f"{n} axes, {kind}", kind=kind)
    assert_readable(fig)
    legends = [ax for ax in fig.axes if ax.get_legend() is not None]
    assert legends, "no legend drawn"
    for ax in legends:
        box, frame = ax.get_legend().get_window_extent(), ax.bbox
        assert box.y0 >= frame.y1 - 1.0, f"legend of {ax.get_ylabel()!r} inside its axes"
        assert box.x0 >= frame.x0 - 1.0 and box.x1 <= frame.x1 + 1.0, f"legend of {ax.get_ylabel()!r} too wide"
    plt.close(fig)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_no_legend_covers_the_limit_lines(axis_runs, n):
    """Issue 22: the legend of the 2-D and 3-D ``mrcontrol simulate`` plots covered the -70 mT/m line."""
    fig = plot_run(axis_runs[n])
    fig.canvas.draw()
    assert sorted(_limit_lines(fig.axes[1])) == [-70.0, 70.0]
    assert fig.axes[1].get_legend().get_texts()[-1].get_text() == "limit ±70 mT/m"
    for ax in fig.axes:                                  # the wall line of the error panel too
        box = ax.get_legend().get_window_extent()
        for level in _limit_lines(ax):
            y = ax.transData.transform((0.0, level))[1]
            assert not box.y0 - 1.0 <= y <= box.y1 + 1.0, f"legend of {ax.get_ylabel()!r} on its line at {level:g}"
    plt.close(fig)


def window_mark(ax):
    """The data box of the rectangle ``indicate_inset_zoom`` drew on ``ax`` (an ``InsetIndicator`` from
    matplotlib 3.10, a ``Rectangle`` patch before)."""
    marks = [c.rectangle for c in ax.get_children() if type(c).__name__ == "InsetIndicator"]
    marks = marks or [p for p in ax.patches if isinstance(p, Rectangle)]
    (mark,) = marks
    return mark.get_bbox()


def test_a_zoom_inset_shows_its_window_over_no_data(axis_runs):
    fig = plot_trajectory_and_gradient(axis_runs[1], zoom=(0.1, 0.12))
    assert_readable(fig)
    ax_u = fig.axes[1]
    (inset,) = ax_u.child_axes
    assert inset.get_xlim() == (0.1, 0.12)
    t, u = inset.get_lines()[0].get_data()
    assert t.min() >= 0.1 and t.max() <= 0.12 and len(t) == 11          # the 2 ms samples of the window
    box = window_mark(ax_u)                                                # the window on the main axes
    assert (box.x0, box.x1) == pytest.approx((0.1, 0.12)) and (box.y0, box.y1) == pytest.approx(inset.get_ylim())
    lo, hi = ax_u.get_ylim()
    data = np.concatenate([ln.get_ydata() for ln in ax_u.get_lines()])
    assert data.max() <= lo + 0.5 * (hi - lo) + 1e-9                     # the inset (top 36 %) covers none
    assert max(ax_u.get_yticks()) <= data.max()                           # no ticks over the empty half
    plt.close(fig)


@pytest.mark.parametrize("zoom, message", [
    ((0.12, 0.1), r"zoom = \(0.12, 0.1\): must be \(t0, t1\) with 0 <= t0 < t1 <= 0.2 s"),
    ((0.1, 9.0), r"zoom = \(0.1, 9.0\): must be \(t0, t1\) with 0 <= t0 < t1 <= 0.2 s"),
    ((float("nan"), 0.1), "must be \\(t0, t1\\) with"),
    ("ab", "zoom = 'ab': must be a pair \\(t0, t1\\) of times in s, or None"),
    (0.1, "zoom = 0.1: must be a pair"),
])
def test_a_zoom_outside_the_run_is_refused(axis_runs, zoom, message):
    with pytest.raises(ParameterError, match=message):
        plot_run(axis_runs[1], zoom=zoom)
    plt.close("all")
