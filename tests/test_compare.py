"""compare-filters: every placement and key, summaries against numpy, the Fig. 3-12b baseline, the goal
verdict, atomic outputs and one-line CLI errors. Short runs (0.5 s) and 4 seeds keep it fast."""

import json
import os

import numpy as np
import pytest

import mrcontrol as mc
from mrcontrol import compare
from mrcontrol.cli import main
from mrcontrol.compare import (
    BASELINE_SETTINGS, GOAL_PEAK_MM, GOAL_TV_RATIO, NOISE_SCENARIO, PLACEMENT_SETTINGS, SUMMARY_METRICS,
    THESIS_SETTINGS, compare_filters, comparison_markdown, write_comparison,
)

N_SEEDS = 4
SHORT = NOISE_SCENARIO.updated({"simulation.duration": 0.5})

SHORT_TOML = """
[simulation]
duration = 0.3
[sensor]
noise = "uniform"
amplitude = 1e-4
[actuator]
u_max = 0.07
"""


@pytest.fixture(scope="module")
def result():
    return compare_filters(SHORT, seeds=N_SEEDS, progress=False)


def _raw_batch(scenario, changes, seeds):
    return mc.simulate_batch([scenario.updated({**changes, "simulation.seed": s}) for s in seeds]).metrics


def test_default_scenario_is_the_thesis_noise_case():
    assert NOISE_SCENARIO.sensor.noise == "uniform"
    assert NOISE_SCENARIO.sensor.amplitude == pytest.approx(1e-4)
    assert NOISE_SCENARIO.actuator.u_max == pytest.approx(0.07)
    assert NOISE_SCENARIO.simulation.duration == pytest.approx(5.0)


def test_every_placement_and_key(result):
    assert list(result["placements"]) == list(mc.PLACEMENTS)
    assert result["seeds"] == list(range(N_SEEDS))
    for p, r in result["placements"].items():
        assert isinstance(r["source"], str) and r["source"]
        assert r["settings"]["filter.placement"] == p
        for k in SUMMARY_METRICS:
            assert set(r[k]) == {"median", "p5", "p95"}
            assert all(np.isfinite(r[k][q]) for q in ("median", "p5", "p95"))
        assert 0.0 <= r["wall_contact_rate"] <= 1.0 and 0.0 <= r["diverged_rate"] <= 1.0
        assert set(r["goal"]) >= {"tv_ratio", "p95_peak_mm", "meets_tv_ratio", "meets_peak", "meets_goal"}
        for k in ("peak_abs_error_mm", "u_total_variation", "rms_u", "saturated_fraction", "wall_contact",
                  "diverged"):
            assert len(r["raw"][k]) == N_SEEDS
    g = result["goal"]
    assert g["tv_ratio_at_least"] == GOAL_TV_RATIO == 3.0
    assert g["p95_peak_below_mm"] == pytest.approx(0.7) and GOAL_PEAK_MM == pytest.approx(0.7)
    assert g["baseline"] == "thesis Fig. 3-12b"


def test_summaries_match_numpy(result):
    for p, r in result["placements"].items():
        raw = {k: np.asarray(v, dtype=float) for k, v in r["raw"].items()}
        assert r["peak_abs_error_mm"]["median"] == pytest.approx(np.median(raw["peak_abs_error_mm"]))
        assert r["peak_abs_error_mm"]["p95"] == pytest.approx(np.percentile(raw["peak_abs_error_mm"], 95))
        for k in ("u_total_variation", "rms_u", "saturated_fraction"):
            assert r[k]["median"] == pytest.approx(np.median(raw[k]), abs=1e-15), (p, k)
            assert r[k]["p5"] == pytest.approx(np.percentile(raw[k], 5), abs=1e-15), (p, k)
            assert r[k]["p95"] == pytest.approx(np.percentile(raw[k], 95), abs=1e-15), (p, k)
        assert r["wall_contact_rate"] == pytest.approx(np.mean(raw["wall_contact"]))
        assert r["wall_contact_rate"] == pytest.approx(np.mean(raw["peak_abs_error_mm"] >= 0.7))
        assert r["diverged_rate"] == pytest.approx(np.mean(raw["diverged"]))


def test_raw_metrics_are_the_placement_settings_on_seeds_0_to_n(result):
    """Each placement's raw metrics are its own settings run on seeds 0..N-1 (the same seeds for all)."""
    for p, r in result["placements"].items():
        changes = {k: v for k, v in PLACEMENT_SETTINGS[p].items() if k != "source"}
        m = _raw_batch(SHORT, changes, range(N_SEEDS))
        for k in ("peak_abs_error_mm", "u_total_variation", "rms_u", "saturated_fraction"):
            np.testing.assert_allclose(r["raw"][k], m[k], rtol=1e-12, err_msg=f"{p} {k}")
        assert len(set(np.round(r["raw"]["u_total_variation"], 12))) > 1, "seeds must differ"


def test_baseline_is_fig_3_12b(result):
    """The baseline is no filter with Gbar 0.0002, Ktsm 370, gamma 0.6 (Fig. 3-12b), on the same seeds."""
    fig = {"filter.placement": "none", "controller.Gbar": 0.0002, "controller.Ktsm": 370.0,
           "controller.gamma": 0.6, "controller.Kd": 20.0, "controller.Kp": 100.0, "controller.lam": 50.0}
    m = _raw_batch(SHORT, fig, range(N_SEEDS))
    g = result["goal"]
    assert g["baseline_tv_median"] == pytest.approx(np.median(m["u_total_variation"]), rel=1e-12)
    assert g["baseline_p95_peak_mm"] == pytest.approx(np.percentile(m["peak_abs_error_mm"], 95), rel=1e-12)
    np.testing.assert_allclose(g["baseline_raw_tv"], m["u_total_variation"], rtol=1e-12)
    b = {k: v for k, v in BASELINE_SETTINGS.items() if k != "source"}
    assert SHORT.updated(b) == SHORT.updated(fig)
    # the thesis's "none" set is the baseline itself
    assert SHORT.updated({k: v for k, v in THESIS_SETTINGS["none"].items() if k != "source"}) == SHORT.updated(fig)


def test_baseline_does_not_depend_on_the_none_settings(result):
    """Overriding the 'none' placement, or leaving it out, still compares against Fig. 3-12b."""
    other = compare_filters(SHORT, seeds=N_SEEDS, placements=["none", "command"], progress=False,
                            settings={"none": {"controller.Gbar": 0.0003, "controller.Ktsm": 150.0}})
    assert other["placements"]["none"]["source"] == "user settings"
    assert other["goal"]["baseline_tv_median"] == pytest.approx(result["goal"]["baseline_tv_median"], rel=1e-12)
    assert other["placements"]["none"]["u_total_variation"]["median"] != pytest.approx(
        result["goal"]["baseline_tv_median"], rel=1e-6)
    only = compare_filters(SHORT, seeds=N_SEEDS, placements=["command"], progress=False)
    assert list(only["placements"]) == ["command"]
    assert only["goal"]["baseline_tv_median"] == pytest.approx(result["goal"]["baseline_tv_median"], rel=1e-12)


def test_goal_verdict_matches_the_numbers(result):
    g = result["goal"]
    met = []
    for p, r in result["placements"].items():
        v = r["goal"]
        ratio = g["baseline_tv_median"] / r["u_total_variation"]["median"]
        assert v["tv_ratio"] == pytest.approx(ratio)
        assert v["p95_peak_mm"] == pytest.approx(r["peak_abs_error_mm"]["p95"])
        assert v["meets_tv_ratio"] == (ratio >= 3.0)
        assert v["meets_peak"] == (r["peak_abs_error_mm"]["p95"] < 0.7)
        assert v["meets_goal"] == (v["meets_tv_ratio"] and v["meets_peak"] and r["diverged_rate"] == 0)
        if v["meets_goal"]:
            met.append(p)
    assert g["met_by"] == met
    assert result["placements"]["none"]["goal"]["tv_ratio"] == pytest.approx(1.0)   # none is the baseline


@pytest.mark.parametrize("tv, peaks, diverged, meets", [
    (2.0, [0.5, 0.6, 0.65, 0.66], False, True),          # 4x below, p95 < 0.7
    (10.0 / 3.0, [0.5, 0.6, 0.65, 0.66], False, True),   # exactly 3x counts
    (3.5, [0.5, 0.6, 0.65, 0.66], False, False),         # < 3x
    (2.0, [0.5, 0.6, 0.7, 0.7], False, False),           # p95 = 0.7 touches the wall
    (2.0, [0.5, 0.6, 0.65, 0.66], True, False),          # a diverged seed
])
def test_goal_rule(tv, peaks, diverged, meets):
    """The verdict rule on synthetic metrics, with a baseline median TV of 10."""
    n = len(peaks)
    metrics = {"peak_abs_error_mm": np.array(peaks), "u_total_variation": np.full(n, tv),
               "rms_u": np.full(n, 0.04), "saturated_fraction": np.zeros(n),
               "wall_contact": np.array(peaks) >= 0.7, "diverged": np.array([diverged] + [False] * (n - 1))}
    s = compare._summarise(metrics, 10.0)
    assert s["goal"]["tv_ratio"] == pytest.approx(10.0 / tv)
    assert s["goal"]["meets_goal"] is meets
    res = {"scenario": SHORT.to_dict(), "seeds": list(range(n)), "runtime_s": 0.0,
           "goal": {"tv_ratio_at_least": 3.0, "p95_peak_below_mm": 0.7, "baseline": "thesis Fig. 3-12b",
                    "baseline_tv_median": 10.0, "baseline_p95_peak_mm": 0.8, "met_by": ["kalman"] if meets else []},
           "placements": {"kalman": {"source": "tuned: test", "settings": {"filter.placement": "kalman"}, **s}}}
    md = comparison_markdown(res)
    row = next(line for line in md.splitlines() if line.startswith("| kalman |"))
    assert f"{10.0 / tv:.2f}×" in row
    assert ("**met**" in row) is meets and ("not met" in row) is (not meets)


def test_markdown_shows_the_verdict_for_every_placement(result):
    md = comparison_markdown(result)
    g = result["goal"]
    assert f"{g['baseline_tv_median']:.3g} T/m" in md
    for p, r in result["placements"].items():
        row = next(line for line in md.splitlines() if line.startswith(f"| {p} |"))
        assert f"{r['goal']['tv_ratio']:.2f}×" in row
        assert f"{r['peak_abs_error_mm']['p95']:.3f}" in row
        assert ("**met**" in row) is r["goal"]["meets_goal"]
        assert r["source"] in row
    assert "Verdict" in md and "seeds 1000–1249, not on the report seeds 0–3" in md


def test_settings_table():
    assert set(PLACEMENT_SETTINGS) == set(mc.PLACEMENTS)
    for p, s in PLACEMENT_SETTINGS.items():
        assert s["source"].startswith(("thesis Fig. ", "tuned: ")), (p, s["source"])
        sc = NOISE_SCENARIO.updated({k: v for k, v in s.items() if k != "source"})
        assert sc.filter.placement == p
    t = THESIS_SETTINGS
    assert (t["none"]["controller.Gbar"], t["none"]["controller.Ktsm"], t["none"]["controller.gamma"]) == (0.0002, 370.0, 0.6)
    assert (t["feedback"]["controller.Gbar"], t["feedback"]["controller.Ktsm"]) == (0.001, 400.0)
    assert (t["command"]["controller.Gbar"], t["command"]["controller.Ktsm"]) == (0.0005, 100.0)
    for p in ("velocity", "acceleration"):
        assert (t[p]["controller.Gbar"], t[p]["controller.Ktsm"]) == (0.0005, 150.0)
    assert t["velocity"]["filter.time_constant"] == 0.01 and t["acceleration"]["filter.time_constant"] == 0.005
    assert "kalman" not in t                                   # the thesis has no Kalman filter
    assert PLACEMENT_SETTINGS["kalman"] is compare.TUNED_SETTINGS["kalman"]
    for name, s in compare.TUNED_SETTINGS.items():
        assert s["source"].startswith("tuned: ") and s["filter.placement"] == "kalman", name
        NOISE_SCENARIO.updated({k: v for k, v in s.items() if k != "source"})


def test_progress_goes_to_stderr(capsys):
    compare_filters(SHORT.updated({"simulation.duration": 0.1}), seeds=1, placements=["none"], progress=True)
    assert "compare-filters" in capsys.readouterr().err
    compare_filters(SHORT.updated({"simulation.duration": 0.1}), seeds=1, placements=["none"], progress=False)
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""


@pytest.mark.parametrize("kwargs, error, message", [
    ({"seeds": 0}, mc.ParameterError, "seeds = 0: must be >= 1"),
    ({"seeds": -5}, mc.ParameterError, "seeds = -5: must be >= 1"),
    ({"seeds": 2.0}, mc.ParameterError, "must be an integer"),
    ({"seeds": True}, mc.ParameterError, "must be an integer"),
    ({"placements": ["lowpass"]}, mc.ParameterError, "placement = 'lowpass'"),
    ({"placements": []}, mc.ParameterError, "at least one placement"),
    ({"settings": {"kalman": {"controller.Gbr": 1.0}}}, mc.UnknownKeyError, "controller.Gbr"),
    ({"settings": {"kalmann": {}}}, mc.UnknownKeyError, "unknown placement 'kalmann'"),
    ({"settings": {"none": {"simulation.seed": 3}}}, mc.ParameterError, "simulation.seed"),
    ({"settings": {"none": {"filter.placement": "kalman"}}}, mc.ParameterError, "does not match"),
    ({"settings": {"none": {"controller.Gbar": -1.0}}}, mc.ParameterError, "controller.Gbar = -1.0"),
    ({"scenario": "thesis.toml"}, mc.ParameterError, "must be a Scenario"),
])
def test_bad_arguments(kwargs, error, message):
    kwargs = {"scenario": SHORT, "progress": False, **kwargs}
    with pytest.raises(error, match=message.replace("(", r"\(").replace(".", r"\.")):
        compare_filters(**kwargs)


def test_write_comparison_files(result, tmp_path):
    paths = write_comparison(result, tmp_path / "out")
    assert sorted(os.listdir(tmp_path / "out")) == ["comparison.json", "comparison.md", "comparison.png"]
    data = json.loads((tmp_path / "out" / "comparison.json").read_text())
    assert list(data["placements"]) == list(mc.PLACEMENTS)
    assert data["goal"]["baseline_tv_median"] == pytest.approx(result["goal"]["baseline_tv_median"])
    png = (tmp_path / "out" / "comparison.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert (tmp_path / "out" / "comparison.md").read_text() == comparison_markdown(result)
    assert set(paths) == {"json", "md", "png"}


def test_write_comparison_renders_before_writing(result, tmp_path, monkeypatch):
    """A failure while rendering leaves no file at all, not a partial set."""
    def boom(_):
        raise RuntimeError("plot failed")

    monkeypatch.setattr(compare, "plot_comparison", boom)
    with pytest.raises(RuntimeError):
        write_comparison(result, tmp_path / "out")
    assert not (tmp_path / "out").exists() or os.listdir(tmp_path / "out") == []


def test_cli_writes_all_three_files_atomically(tmp_path, capsys, monkeypatch):
    f = tmp_path / "s.toml"
    f.write_text(SHORT_TOML)
    out = tmp_path / "out"
    replaced = []
    real_replace = os.replace

    def spy(src, dst):
        replaced.append((os.fspath(src), os.fspath(dst)))
        return real_replace(src, dst)

    monkeypatch.setattr(mc._io.os, "replace", spy)
    assert main(["compare-filters", str(f), "--seeds", "2", "--out", str(out), "--quiet"]) == 0
    names = ["comparison.json", "comparison.md", "comparison.png"]
    assert sorted(os.listdir(out)) == names                    # no temporary file left behind
    targets = {os.path.basename(d): s for s, d in replaced}
    for name in names:
        src = targets[name]                                     # each file arrived by a rename …
        assert os.path.dirname(src) == str(out) and os.path.basename(src).startswith(".tmp-")  # … of a temp beside it
    data = json.loads((out / "comparison.json").read_text())
    assert data["seeds"] == [0, 1] and list(data["placements"]) == list(mc.PLACEMENTS)
    assert data["scenario"]["simulation"]["duration"] == pytest.approx(0.3)
    text = capsys.readouterr()
    assert "2 seeds x 6 placements" in text.out and text.err == ""
    for p in mc.PLACEMENTS:
        assert p in text.out


def test_cli_thesis_gains(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SHORT_TOML)
    assert main(["compare-filters", str(f), "--seeds", "1", "--out", str(tmp_path / "o"), "--quiet",
                 "--thesis-gains"]) == 0
    data = json.loads((tmp_path / "o" / "comparison.json").read_text())
    for p, s in THESIS_SETTINGS.items():
        assert data["placements"][p]["source"] == s["source"]
        assert data["placements"][p]["settings"]["controller.Gbar"] == s["controller.Gbar"]
    assert main(["compare-filters", str(f), "--seeds", "1", "--out", str(tmp_path / "k"), "--quiet",
                 "--kalman-low-chatter"]) == 0
    data = json.loads((tmp_path / "k" / "comparison.json").read_text())
    low = compare.TUNED_SETTINGS["kalman-low-chatter"]
    assert data["placements"]["kalman"]["source"] == low["source"]
    assert data["placements"]["kalman"]["settings"]["filter.process_noise"] == low["filter.process_noise"]


@pytest.mark.parametrize("args, text, message", [
    (["--seeds", "0"], SHORT_TOML, "seeds = 0: must be >= 1"),
    (["--seeds", "-3"], SHORT_TOML, "seeds = -3: must be >= 1"),
    ([], "[controller]\nGbr = 1\n", "unknown key controller.Gbr"),
    ([], "[controler]\nGbar = 1\n", r"unknown section \[controler\]"),
    ([], "[sensor]\nnoise = \"pink\"\n", "sensor.noise = 'pink'"),
    ([], "[controller\nGbar = 1\n", "is not valid TOML"),
    ([], "[simulation]\nduration = 0.301\n", "whole number of sample times"),
    ([], None, "cannot read scenario file"),                   # None: the file does not exist
])
def test_cli_bad_input_one_line(tmp_path, capsys, args, text, message):
    import re

    out = tmp_path / "out"
    f = tmp_path / "s.toml"
    if text is not None:
        f.write_text(text)
    assert main(["compare-filters", str(f), *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrcontrol: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert re.search(message, err), err
    assert not out.exists()                                    # nothing written
