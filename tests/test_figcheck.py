"""The figure checks themselves (tests/figcheck.py): each problem a reader would see is found, and a clean
figure has none. Without this, a figure test that calls ``assert_readable`` could pass on anything."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from figcheck import assert_readable, problems  # noqa: E402

X = np.linspace(0.0, 1.0, 50)


def _clean():
    fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
    ax.plot(X, X, label="data")
    ax.axhline(0.9, color="r", ls=":", label="limit")
    ax.set(xlabel="time (s)", ylabel="error (mm)", title="a short title")
    ax.legend(loc="upper left")
    return fig, ax


def test_a_clean_figure_has_no_problem():
    fig, _ = _clean()
    assert problems(fig) == []
    assert_readable(fig)
    plt.close(fig)


def _clipped(ax):
    ax.set_title("a title far too long for a figure five inches wide, which the saved picture cuts at both ends")


def _overlap(ax):
    ax.annotate("first label", (0.5, 0.2))
    ax.annotate("second label", (0.5, 0.2))


def _covers(ax):
    ax.legend(loc="center")


def _log_ticks(ax):
    ax.set_yscale("log")
    ax.set_ylim(1.5, 9.5)                           # only minor ticks: 2×10⁰ … 9×10⁰


def _image(ax):
    ax.pcolormesh(np.arange(4), np.arange(4), np.ones((3, 3)))
    ax.legend(loc="upper left")


@pytest.mark.parametrize(("spoil", "found"), [
    (_clipped, "clipped: 'a title far too long"),
    (_overlap, "overlap: 'first label' and 'second label'"),
    (_covers, "covers: the legend of 'a short title' covers"),
    (_log_ticks, "tick: "),
    (_image, "covers: the legend of 'a short title' lies on the image's cells"),
])
def test_each_problem_is_found(spoil, found):
    fig, ax = _clean()
    spoil(ax)
    found_all = problems(fig)
    assert any(p.startswith(found) for p in found_all), found_all
    with pytest.raises(AssertionError, match="the figure is not readable"):
        assert_readable(fig)
    plt.close(fig)


def test_a_legend_may_cross_a_guide_line_but_not_a_data_line():
    fig, ax = plt.subplots(figsize=(5, 3.5), layout="constrained")
    ax.axhline(0.5, label="limit")                   # a guide spanning the axes
    ax.plot([0.0, 1.0], [1.0, 1.0], label="data")
    ax.set_ylim(0.0, 1.2)
    ax.legend(loc="center left")                    # over the guide, off the data line
    assert problems(fig) == []
    ax.plot(X, 0.5 + 0 * X, label="a data line through the legend")
    ax.legend(loc="center left")
    assert any(p.startswith("covers:") for p in problems(fig))
    plt.close(fig)
