"""The Pareto frontier of the filter placements: seeds, Pareto flags, held-out judgement, files, CLI."""

import csv
import io
import json
import os

import numpy as np
import pytest

from mrcontrol.cli import main
from mrcontrol.errors import ParameterError
from mrcontrol.presets import NOISE_SCENARIO, THESIS_SETTINGS
from mrcontrol.studies import frontier as fr
from mrcontrol.studies import frontier_report as frr
from mrcontrol.studies.frontier import (
    MIN_HELD_OUT,
    frontier,
    frontier_csv,
    frontier_markdown,
    frontier_seeds,
    pareto_flags,
    write_frontier,
)
from mrcontrol.studies.tune import evaluate_gains
from mrcontrol.toml_text import scenario_toml

SHORT = NOISE_SCENARIO.updated({"simulation.duration": 0.6})
TUNING, HELD = [0, 1, 2], [500, 501, 502, 503, 504, 505]
THESIS_LABELS = {f"thesis {p}" for p in THESIS_SETTINGS if p != "none"}


@pytest.fixture(scope="module")
def tiny():
    """2 placements, 1 cap, 3 tuning seeds, 6 held-out seeds (the private knob), a budget of 6 sets."""
    return frontier(SHORT, placements=["none", "feedback"], tuning_seeds=TUNING, held_out_seeds=HELD, caps=[0.6],
                    budget=6, progress=False, _min_held_out=1)


@pytest.mark.parametrize("p95, tv, expected", [
    ([0.5], [10.0], [True]),
    ([0.5, 0.6], [10.0, 20.0], [True, False]),                         # dominated on both
    ([0.5, 0.6], [20.0, 10.0], [True, True]),                          # a trade-off: both optimal
    ([0.5, 0.5], [10.0, 20.0], [True, True]),                          # a tie in p95 is not "lower"
    ([0.5, 0.5], [10.0, 10.0], [True, True]),                          # identical points
    ([0.4, 0.6, 0.7, 0.5, 0.8], [30.0, 20.0, 25.0, 24.0, 5.0], [True, True, False, True, True]),
    ([0.5, float("nan"), 0.9], [10.0, 1.0, 12.0], [True, False, False]),  # NaN never optimal, dominates nothing
    ([float("inf"), 0.9], [1.0, 2.0], [False, True]),
])
def test_pareto_flags_on_hand_made_points(p95, tv, expected):
    assert pareto_flags(p95, tv) == expected


def test_pareto_flags_refuses_mismatched_lengths():
    with pytest.raises(ParameterError, match="same length"):
        pareto_flags([0.1, 0.2], [1.0])


def test_seed_sets_are_disjoint_and_large_enough():
    tuning, held = frontier_seeds(20, 200)
    assert not set(tuning) & set(held) and len(held) == 200
    with pytest.raises(ParameterError, match="overlaps the tuning seeds"):
        frontier_seeds([0, 1, 2], [2, 3] + list(range(1000, 1300)))
    with pytest.raises(ParameterError, match=f"at least {MIN_HELD_OUT} held-out seeds"):
        frontier_seeds(20, MIN_HELD_OUT - 1)
    with pytest.raises(ParameterError, match="at least 200 held-out seeds"):   # the public default enforces it
        frontier(SHORT, placements=["none"], tuning_seeds=3, held_out_seeds=50, progress=False)
    with pytest.raises(ParameterError, match="overlaps"):
        frontier(SHORT, placements=["none"], tuning_seeds=TUNING, held_out_seeds=[2, 7], progress=False,
                 _min_held_out=1)


@pytest.mark.parametrize("kw, match", [({"caps": []}, "caps"), ({"caps": [0.5, -1]}, "caps"),
                                       ({"budget": 0}, "budget"), ({"placements": ["bogus"]}, "placement"),
                                       ({"observer_prior": "maybe"}, "observer_prior")])
def test_bad_input_is_refused(kw, match):
    with pytest.raises(ParameterError, match=match):
        frontier(SHORT, tuning_seeds=3, held_out_seeds=HELD, progress=False, _min_held_out=1, **kw)


def test_result_holds_tuned_thesis_and_baseline_points(tiny):
    assert tiny["tuning_seeds"] == TUNING and tiny["held_out_seeds"] == HELD
    pts = tiny["points"]
    kinds = [p["kind"] for p in pts]
    assert kinds.count("baseline") == 1 and kinds.count("tuned") == 2
    assert {p["label"].split(" (")[0] for p in pts if p["kind"] == "thesis"} == THESIS_LABELS
    for p in pts:
        assert p["settings"]["filter.placement"] == p["placement"]
        assert 0.0 <= p["wall_contact_fraction"] <= 1.0
        assert np.isfinite(p["p95_peak_mm"]) and p["median_tv"] > 0
    tuned = {p["placement"]: p for p in pts if p["kind"] == "tuned"}
    assert set(tuned) == {"none", "feedback"} and all(p["cap_mm"] == 0.6 for p in tuned.values())
    assert "filter.time_constant" in tuned["feedback"]["settings"]
    assert "filter.time_constant" not in tuned["none"]["settings"]
    base = next(p for p in pts if p["kind"] == "baseline")
    assert base["tv_cut"] == pytest.approx(1.0)
    for p in pts:
        assert p["tv_cut"] == pytest.approx(base["median_tv"] / p["median_tv"])


def test_points_are_judged_on_the_held_out_seeds(tiny):
    p = next(p for p in tiny["points"] if p["kind"] == "tuned" and p["placement"] == "feedback")
    m = evaluate_gains(SHORT, [p["settings"]], HELD)[0]
    assert p["p95_peak_mm"] == pytest.approx(m["p95_peak_abs_error_mm"])
    assert p["median_tv"] == pytest.approx(m["median_u_total_variation"])
    assert p["wall_contact_fraction"] == pytest.approx(m["wall_contact_fraction"])
    t = evaluate_gains(SHORT, [p["settings"]], TUNING)[0]
    assert p["tuning"]["p95_peak_mm"] == pytest.approx(t["p95_peak_abs_error_mm"])
    assert p["tuning"]["feasible"] == (t["p95_peak_abs_error_mm"] < 0.6)


def test_pareto_flags_and_fronts_of_the_result(tiny):
    pts = tiny["points"]
    assert [p["pareto"] for p in pts] == pareto_flags([p["p95_peak_mm"] for p in pts], [p["median_tv"] for p in pts])
    for place, labels in tiny["fronts"].items():
        own = [p for p in pts if p["placement"] == place]
        flags = pareto_flags([p["p95_peak_mm"] for p in own], [p["median_tv"] for p in own])
        assert [p["pareto_in_placement"] for p in own] == flags
        assert set(labels) == {p["label"] for p, f in zip(own, flags) if f}
        tvs = [next(p["median_tv"] for p in own if p["label"] == lbl) for lbl in labels]
        assert tvs == sorted(tvs)


def test_table_names_every_point_with_its_wall_fraction(tiny):
    md = frontier_markdown(tiny)
    rows = list(csv.DictReader(io.StringIO(frontier_csv(tiny))))
    assert len(rows) == len(tiny["points"])
    for p, row in zip(tiny["points"], rows):
        assert p["label"] in md and row["label"] == p["label"]
        assert float(row["wall_contact_fraction"]) == pytest.approx(p["wall_contact_fraction"])
        assert row["pareto"] == str(p["pareto"])
    assert all(lbl in md for lbl in THESIS_LABELS) and "held-out" in md


def test_files_are_written_whole_or_not_at_all(tiny, tmp_path, monkeypatch):
    paths = write_frontier(tiny, tmp_path / "out")
    assert sorted(os.listdir(tmp_path / "out")) == ["frontier.csv", "frontier.json", "frontier.md", "frontier.png"]
    assert json.loads(open(paths["json"]).read())["held_out_seeds"] == HELD
    assert open(paths["png"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert open(paths["md"]).read() == frontier_markdown(tiny)

    def broken(r, ax=None):
        raise RuntimeError("plot failed")
    monkeypatch.setattr(frr, "plot_frontier", broken)
    with pytest.raises(RuntimeError, match="plot failed"):
        write_frontier(tiny, tmp_path / "none")
    assert not (tmp_path / "none").exists()


def test_cli_refuses_fewer_than_200_held_out_seeds(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["compare-filters", "--frontier", "--held-out-seeds", "199", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--held-out-seeds = 199" in err and "200" in err
    assert not out.exists()
    assert main(["compare-filters", "--budget", "3", "--out", str(out)]) == 2
    assert "only with --frontier" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_frontier_writes_its_files(tmp_path, capsys):
    src = tmp_path / "short.toml"
    src.write_text(scenario_toml(SHORT.to_dict()))
    out = tmp_path / "o"
    assert main(["compare-filters", str(src), "--frontier", "--tuning-seeds", "2", "--budget", "1", "--quiet",
                 "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["frontier.csv", "frontier.json", "frontier.md", "frontier.png"]
    r = json.loads((out / "frontier.json").read_text())
    assert len(r["held_out_seeds"]) == MIN_HELD_OUT and r["scenario_label"] == "short.toml"
    out_text = capsys.readouterr().out
    assert "frontier.md" in out_text
    printed = [line for line in out_text.splitlines() if line.startswith("Pareto:")]
    assert printed == fr.pareto_lines(r) and len(set(printed)) == len(printed)


def _made(rows):
    """A frontier-shaped result of hand-made points (label, kind, placement, cap, TV, p95, wall, set id)."""
    points, metrics = [], []
    for label, kind, placement, cap, tv, p95, wall, set_id in rows:
        points.append({"label": label, "kind": kind, "placement": placement, "cap_mm": cap, "source": label,
                       "settings": {"filter.placement": placement, "set": set_id}, "tuning": None})
        metrics.append({"median_u_total_variation": tv, "p95_peak_abs_error_mm": p95, "median_peak_abs_error_mm": p95,
                        "wall_contact_fraction": wall, "diverged_fraction": 0.0})
    rows, fronts, base = fr._rows(points, metrics)
    return {"points": rows, "fronts": fronts, "baseline": base, "tuning_seeds": [0, 1, 2], "budget": 10,
            "evaluations": 3, "held_out_seeds": list(range(1000, 1200)), "scenario_label": "made",
            "observer_prior": "none", "runtime_s": 1.0}


# the frontier run of the issue: three observer caps kept one set (printed three times before)
MADE = [
    ("observer cap 0.45 mm", "tuned", "observer", 0.45, 11.07, 0.5115, 0.0, 10),
    ("observer cap 0.55 mm", "tuned", "observer", 0.55, 1.937, 0.4703, 0.0, 11),
    ("observer cap 0.65 mm", "tuned", "observer", 0.65, 1.937, 0.4703, 0.0, 11),
    ("observer cap 0.75 mm", "tuned", "observer", 0.75, 1.937, 0.4703, 0.0, 11),
    ("kalman cap 0.45 mm", "tuned", "kalman", 0.45, 41.99, 0.4522, 0.0, 8),
    ("baseline (Fig. 3-12b)", "baseline", "none", None, 22.17, 0.7821, 0.345, 12),
    ("thesis command (Fig. 3-15b)", "thesis", "command", None, 50.0, 3.99, 1.0, 14),
]


def test_pareto_lines_print_each_distinct_point_once():
    r = _made(MADE)
    assert [p["label"] for p in r["points"] if p["pareto"]] == [
        "observer cap 0.55 mm", "observer cap 0.65 mm", "observer cap 0.75 mm", "kalman cap 0.45 mm"]
    lines = fr.pareto_lines(r)
    assert lines == [
        "Pareto: observer caps 0.55, 0.65, 0.75 mm  p95 peak 0.4703 mm, median TV 1.937 T/m, "
        "11.45× better than (below) the baseline, wall contact 0 %",
        "Pareto: kalman cap 0.45 mm                 p95 peak 0.4522 mm, median TV 41.99 T/m, "
        "1.894× worse than (above) the baseline, wall contact 0 %"]
    assert len(set(lines)) == len(lines)


def test_pareto_lines_name_the_baseline_as_baseline():
    r = _made([MADE[5], ("none cap 0.45 mm", "tuned", "none", 0.45, 64.0, 0.53, 0.0, 0)])
    assert fr.pareto_lines(r) == [                                       # in the order of the points
        "Pareto: baseline (Fig. 3-12b)              p95 peak 0.7821 mm, median TV 22.17 T/m, baseline, "
        "wall contact 34.5 %",
        "Pareto: none cap 0.45 mm                   p95 peak 0.53 mm, median TV 64 T/m, 2.887× worse than (above) "
        "the baseline, wall contact 0 %"]


def test_markdown_words_the_tv_cut_and_merges_one_set():
    md = frontier_markdown(_made(MADE))
    assert "| TV vs baseline |" in md and "TV cut" not in md
    assert "| observer cap 0.55 mm | observer | 0.55 | 0.4703 | 0 % | 1.937 | 11.45× better (below) | **yes** |" in md
    assert "| kalman cap 0.45 mm | kalman | 0.45 | 0.4522 | 0 % | 41.99 | 1.894× worse (above) | **yes** |" in md
    assert "| baseline (Fig. 3-12b) | none |  | 0.7821 | 34.5 % | 22.17 | baseline |" in md
    assert "- **observer**: observer caps 0.55, 0.65, 0.75 mm" in md      # its own front, one set once
    assert "observer cap 0.45 mm" not in md.split("## Fronts per placement")[1]   # off its own front
