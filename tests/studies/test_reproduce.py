"""`mrcontrol reproduce`: every noise-free figure of the thesis against its reported numbers."""

import json

import matplotlib
import numpy as np
import pytest
from figcheck import assert_readable

from mrcontrol.errors import ParameterError
from mrcontrol.studies.reproduce import (
    ZOOM_WINDOWS,
    _expand,
    evaluate_check,
    figure_ids,
    figure_members,
    figure_scenario,
    plot_figure,
    run_figures,
    thesis_figures,
)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ISSUE_FIGURES = ["3-4a", "3-4b", "3-4c", "3-5a", "3-5b", "3-5c", "3-6a", "3-6b", "3-6c",
                 "3-7a", "3-7b", "3-7c", "3-8", "3-10a", "3-10b", "3-10c"]
NOISE_FIGURES = ["3-11", "3-12a", "3-12b", "3-12c", "3-14a", "3-14b", "3-15a", "3-15b", "3-16a", "3-16b",
                 "3-17a", "3-17b", "3-18a", "3-18b", "3-18c"]
PLANE_FIGURES = ["3-19-nominal", "3-19a-c", "3-19d-f", "3-19g-i"]
# Verdicts measured over seeds 0-49 (see README, "Noise figures"): where the thesis's single draw lies
# outside our 5-95 % range. A change here is a change of the reproduction and must be documented.
NOISE_VERDICTS = {
    "3-11": "pass", "3-12a": "pass (measured error)", "3-12b": "pass (measured error)", "3-12c": "FAIL",
    "3-14a": "pass", "3-14b": "pass", "3-15a": "pass", "3-15b": "pass", "3-16a": "pass", "3-16b": "pass",
    "3-17a": "FAIL", "3-17b": "FAIL", "3-18a": "pass", "3-18b": "pass", "3-18c": "FAIL",
}


def test_table_covers_the_figures():
    assert figure_ids() == ISSUE_FIGURES + NOISE_FIGURES + PLANE_FIGURES
    for row in thesis_figures()["figures"]:
        assert row["checks"], row["id"]


@pytest.mark.parametrize("fig", ISSUE_FIGURES)
def test_figure_matches_thesis(reproduced, fig):
    _, table = reproduced
    row = table[fig]
    failed = [c for c in row["checks"] if not c["passed"]]
    assert row["verdict"] == "pass", failed


# The issue's acceptance criteria, restated directly on the metrics (independent of the JSON table).
@pytest.mark.parametrize("fig, metric, lo, hi", [
    ("3-4a", "transient_peak_mm", 3.6 * 0.9, 3.6 * 1.1),
    ("3-4a", "hold_min_mm", -1.27 * 1.1, -1.27 * 0.9),
    ("3-4a", "hold_max_mm", 1.25 * 0.9, 1.25 * 1.1),
    ("3-4b", "transient_peak_mm", 1.23 * 0.9, 1.23 * 1.1),
    ("3-4b", "hold_min_mm", -0.37 - 0.08, -0.37 + 0.08),
    ("3-4b", "hold_max_mm", 0.35 - 0.08, 0.35 + 0.08),
    ("3-5a", "transient_peak_mm", 0.34, 0.42),
    ("3-5a", "hold_min_mm", -0.11, -0.07),
    ("3-5a", "hold_max_mm", 0.05, 0.09),
    ("3-5b", "transient_peak_mm", 0.24, 0.32),
    ("3-5b", "hold_min_mm", -0.096, -0.056),
    ("3-5b", "hold_max_mm", 0.04, 0.08),
    ("3-6a", "transient_peak_mm", 0.32, 0.40),
    ("3-6a", "hold_min_mm", -0.12, -0.08),
    ("3-6a", "hold_max_mm", 0.06, 0.10),
    ("3-6b", "transient_peak_mm", 0.28, 0.36),
    ("3-6b", "hold_min_mm", -0.12, -0.08),
    ("3-6b", "hold_max_mm", 0.06, 0.10),
    ("3-10a", "windup_excursion_mm", 1.5, 2.5),
    ("3-10b", "windup_excursion_mm", 0.3, 0.45),
    ("3-10c", "windup_excursion_mm", -1.0, 0.1),
    ("3-7c", "disturbance_peak_mm", 0.12, 0.16),
])
def test_issue_criteria(reproduced, fig, metric, lo, hi):
    value = reproduced[1][fig]["metrics"][metric]
    assert lo <= value <= hi, f"{fig} {metric} = {value}"


def test_relative_criteria(reproduced):
    m = {k: v["metrics"] for k, v in reproduced[1].items()}
    assert m["3-4c"]["max_abs_u"] >= 10 * m["3-4b"]["max_abs_u"]
    assert m["3-7a"]["transient_peak_mm"] == pytest.approx(m["3-5b"]["transient_peak_mm"], rel=0.05)
    assert m["3-7a"]["max_abs_u"] == pytest.approx(m["3-5b"]["max_abs_u"], rel=0.05)
    for k in ("hold_min_mm", "hold_max_mm"):
        assert abs(m["3-7a"][k] - m["3-5b"][k]) <= 0.01
    assert m["3-7b"]["disturbance_peak_mm"] > m["3-5b"]["disturbance_peak_mm"]
    assert m["3-10c"]["saturated_fraction"] > 0


@pytest.mark.parametrize("fig", NOISE_FIGURES)
def test_noise_figure_verdicts(reproduced, fig):
    row = reproduced[1][fig]
    assert row["seeds"] == 50
    assert row["verdict"] == NOISE_VERDICTS[fig], row["checks"]
    for c in row["checks"]:
        if "range" in c:                               # the verdict is the thesis value inside our range
            lo, hi = c["range"]
            assert c["passed"] == (lo <= c["target"] <= hi)
            assert lo <= row["metrics"][c["metric"]] <= hi     # the median lies inside its own range


def test_noise_statements(reproduced):
    m = {k: v["metrics"] for k, v in reproduced[1].items()}
    # Fig. 3-12b is the only gain set that meets the 0.7 mm target; report the fraction of seeds.
    assert m["3-12b"]["wall_free_fraction"] > 0.5
    assert m["3-12a"]["wall_free_fraction"] < 0.1 and m["3-12c"]["wall_free_fraction"] < 0.1
    # 3-11: TDC alone under noise gives a very big error.
    assert m["3-11"]["peak_abs_error_mm"] > 5.0
    # 3-14/3-15: the external filters are worse than 3-12b.
    for fig in ("3-14a", "3-14b", "3-15a", "3-15b"):
        assert m[fig]["peak_abs_error_mm"] > m["3-12b"]["peak_abs_error_mm"], fig
    # 3-18: the transient peak is about 0.65 mm for every time constant.
    for fig in ("3-18a", "3-18b", "3-18c"):
        assert 0.55 < m[fig]["transient_peak_mm"] < 0.75, fig


@pytest.mark.parametrize("fig", PLANE_FIGURES)
def test_plane_figures_pass(reproduced, fig):
    assert reproduced[1][fig]["verdict"] == "pass", reproduced[1][fig]["checks"]


def test_plane_statements(reproduced):
    t = reproduced[1]
    # 3-19a-c: no wall contact with drag +20 %, and tracking barely degrades.
    assert t["3-19a-c"]["metrics"]["wall_contact"] is False
    assert t["3-19a-c"]["metrics"]["min_wall_clearance_mm"] > 0.3
    assert abs(t["3-19a-c"]["metrics"]["peak_abs_error_mm"] - t["3-19-nominal"]["metrics"]["peak_abs_error_mm"]) < 0.05
    # 3-19d-i: with noise, the thesis's largest error 0.6 mm lies in our range over seeds; it saturates.
    for fig in ("3-19d-f", "3-19g-i"):
        lo, hi = t[fig]["ranges"]["peak_abs_error_mm"]
        assert lo <= 0.6 <= hi, fig
        assert t[fig]["metrics"]["saturated_fraction"] > 0
        assert t[fig]["metrics"]["wall_contact"] == 0.0


def test_kaw_is_recorded(reproduced):
    assert reproduced[1]["3-10c"]["scenario"]["controller.Kaw"] == 2.0
    assert figure_scenario("3-10c").controller.Kaw == 2.0


def test_outputs_written(reproduced):
    out, table = reproduced
    data = json.loads((out / "results.json").read_text())
    every = ISSUE_FIGURES + NOISE_FIGURES + PLANE_FIGURES
    assert set(data["figures"]) == set(every)
    md = (out / "results.md").read_text()
    n_pass = sum(v == "pass" for v in NOISE_VERDICTS.values()) + len(ISSUE_FIGURES) + len(PLANE_FIGURES)
    assert f"{n_pass} of {len(every)} figures pass" in md
    for fig in every:
        png = out / f"fig_{fig}.png"
        assert png.stat().st_size > 10_000, fig
        assert f"| {fig} |" in md
    assert not list(out.glob(".tmp-*"))


@pytest.mark.parametrize("request_, expected", [
    (["3-5b"], ["3-5b"]),
    (["3-10"], ["3-10a", "3-10b", "3-10c"]),
    (["3-8", "3-4c"], ["3-8", "3-4c"]),
    (["fig3-8"], ["3-8"]),
    (["3-19"], ["3-19a-c", "3-19d-f", "3-19g-i"]),
    (["3-1"], None),
])
def test_figure_selection(request_, expected):
    if expected is None:
        with pytest.raises(ParameterError, match="unknown"):
            _expand(request_)
    else:
        assert _expand(request_) == expected


def test_unknown_figure_rejected():
    with pytest.raises(ParameterError, match="figure '3-99': unknown"):
        _expand(["3-99"])


@pytest.mark.parametrize("check, values, ref, passed", [
    ({"metric": "a", "thesis": 1.0, "abs_tol": 0.1}, {"a": 1.09}, None, True),
    ({"metric": "a", "thesis": 1.0, "abs_tol": 0.1}, {"a": 1.11}, None, False),
    ({"metric": "a", "thesis": -2.0, "rel_tol": 0.1}, {"a": -2.19}, None, True),
    ({"metric": "a", "thesis": -2.0, "rel_tol": 0.1}, {"a": -1.79}, None, False),
    ({"metric": "a", "range": [1, 2]}, {"a": 2.5}, None, False),
    ({"metric": "a", "at_most": 0.1}, {"a": 0.1}, None, False),
    ({"metric": "a", "ref": "x", "ratio_at_least": 10}, {"a": 9.9}, {"a": 1.0}, False),
    ({"metric": "a", "ref": "x", "greater": True}, {"a": 1.1}, {"a": 1.0}, True),
    ({"metric": "b", "equals": False}, {"b": True}, None, False),
    ({"metric": "a", "above": 0.7}, {"a": 0.7}, None, False),
    ({"metric": "a", "above": 0.7}, {"a": 0.71}, None, True),
])
def test_evaluate_check(check, values, ref, passed):
    assert evaluate_check(check, values, ref)["passed"] is passed


@pytest.mark.parametrize("target, lo, hi, passed", [(0.5, 0.4, 0.6, True), (0.61, 0.4, 0.6, False),
                                                    (-0.3, -0.2, -0.1, False), (-0.2, -0.2, -0.1, True)])
def test_seed_range_check(target, lo, hi, passed):
    check = {"metric": "a", "thesis": target, "in_seed_range": True}
    out = evaluate_check(check, {"a": (lo + hi) / 2}, None, {"a": (lo, hi)})
    assert out["passed"] is passed and out["range"] == [lo, hi]


# The figures issue 22 found unreadable, one of each plot kind: 3-4c (a chattering command), 3-17a (its
# legend lay on the data), 3-8 (the limit lines), 3-12b and 3-19d-f (a noise band; two axes, the plane);
# and 3-5b, which has no inset. Noise figures with 2 seeds, to keep it cheap.
DRAWN = ["3-4c", "3-17a", "3-8", "3-12b", "3-19d-f", "3-5b"]


@pytest.fixture(scope="module")
def drawn():
    """``run_figures(DRAWN, seeds=2)``."""
    return run_figures(DRAWN, progress=False, seeds=2)


@pytest.mark.parametrize("fig_id, n_members", [("3-5b", 1), ("3-12b", 2), ("3-19d-f", 2)])
def test_run_figures_runs_figure_members(drawn, fig_id, n_members):
    members = figure_members(fig_id, seeds=2)
    assert len(members) == n_members and members[0] == figure_scenario(fig_id, seed=0)
    result = drawn[fig_id]["result"]
    assert (result.scenarios if n_members > 1 else [result.scenario]) == members
    assert [sc.simulation.seed for sc in figure_members(fig_id)] == list(range(50 if n_members > 1 else 1))


def test_figure_members_refuses_an_unknown_figure():
    with pytest.raises(ParameterError, match="figure '3-99': unknown"):
        figure_members("3-99")


@pytest.mark.parametrize("fig_id", DRAWN)
def test_figures_are_readable_with_their_legends_above_the_axes(drawn, fig_id):
    fig = plot_figure(fig_id, drawn[fig_id])
    assert_readable(fig)
    assert fig.texts[0].get_text().startswith(f"Fig. {fig_id}: ")
    legends = [ax for ax in fig.axes if ax.get_legend() is not None]
    assert legends or fig_id == "3-4c"
    for ax in legends:
        assert ax.get_legend().get_window_extent().y0 >= ax.bbox.y1 - 1.0, (fig_id, ax.get_ylabel())
    plt.close(fig)


def test_fig_3_4c_zooms_into_its_chattering_command(drawn):
    fig = plot_figure("3-4c", drawn["3-4c"])
    ax_u = fig.axes[1]
    assert ax_u.get_ylabel() == "field gradient (mT/m)"
    (inset,) = ax_u.child_axes
    assert inset.get_xlim() == ZOOM_WINDOWS["3-4c"] == (2.5, 2.56)
    t, u = inset.get_lines()[0].get_data()
    assert len(t) == 31                                   # every 2 ms sample of the 60 ms window
    assert np.count_nonzero(np.diff(np.sign(u))) >= 6     # the switching is visible: 3 periods and more
    assert np.ptp(u) > 2000.0                             # of more than ±1000 mT/m
    marks = [c.rectangle for c in ax_u.get_children() if type(c).__name__ == "InsetIndicator"]  # mpl >= 3.10
    (mark,) = marks or [p for p in ax_u.patches if type(p).__name__ == "Rectangle"]             # before
    box = mark.get_bbox()                                 # the window marked on the main axes
    assert (box.x0, box.x1) == pytest.approx((2.5, 2.56))
    assert not plot_figure("3-5b", drawn["3-5b"]).axes[1].child_axes
    plt.close("all")
