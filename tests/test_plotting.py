"""Thesis-style plots: error in mm, gradient in mT/m, the limit drawn; each draws into a user's Axes."""

import matplotlib
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.errors import ParameterError
from mrcontrol.plotting import plot_error_and_gradient, plot_plane, plot_run, plot_trajectory_and_gradient
from mrcontrol.studies.filter_comparison import compare_filters, plot_comparison
from mrcontrol.studies.sweep import heatmap, sweep

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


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
