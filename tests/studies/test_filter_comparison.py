"""compare-filters: every placement and key, summaries against numpy, the scenario's own settings by
default and the presets only when asked for, the baseline, the goal verdict, atomic outputs and one-line
CLI errors. Short runs (0.3-0.5 s) and 2-4 seeds keep it fast."""

import json
import os

import numpy as np
import pytest

import mrcontrol as mc
from mrcontrol.cli import main
from mrcontrol.studies import filter_comparison as compare
from mrcontrol.studies.filter_comparison import (
    BASELINE_SETTINGS,
    GOAL_PEAK_MM,
    GOAL_TV_RATIO,
    NOISE_SCENARIO,
    NOISE_SCENARIO_LABEL,
    PLACEMENT_SETTINGS,
    SETTINGS_PRESETS,
    SUMMARY_METRICS,
    THESIS_SETTINGS,
    TUNED_SETTINGS,
    compare_filters,
    comparison_markdown,
    write_comparison,
)

N_SEEDS = 4
SHORT = NOISE_SCENARIO.updated({"simulation.duration": 0.5})
FIG_3_12B = {"controller.Gbar": 0.0002, "controller.Ktsm": 370.0, "controller.gamma": 0.6,
             "controller.Kd": 20.0, "controller.Kp": 100.0, "controller.lam": 50.0}

SHORT_TOML = """
[simulation]
duration = 0.3
[sensor]
noise = "uniform"
amplitude = 1e-4
[actuator]
u_max = 0.07
"""


def _own_toml(ktsm, time_constant=0.02, process_noise=1e5):
    """A short noisy scenario file with its own controller and filter settings (not the thesis's)."""
    return SHORT_TOML + (f"[controller]\nGbar = 0.0004\nKtsm = {ktsm}\ngamma = 0.7\n"
                         f"[filter]\ntime_constant = {time_constant}\nprocess_noise = {process_noise}\n")


@pytest.fixture(scope="module")
def result():
    return compare_filters(SHORT, seeds=N_SEEDS, progress=False, label="short")


@pytest.fixture(scope="module")
def tuned():
    return compare_filters(SHORT, seeds=N_SEEDS, settings="tuned", progress=False, label="short")


def _raw_batch(scenario, changes, seeds):
    return mc.simulate_batch([scenario.updated({**changes, "simulation.seed": s}) for s in seeds]).metrics


def _tv(r, p):
    return np.asarray(r["placements"][p]["raw"]["u_total_variation"])


def test_default_scenario_is_the_thesis_noise_case_with_fig_3_12b_gains():
    assert NOISE_SCENARIO.sensor.noise == "uniform"
    assert NOISE_SCENARIO.sensor.amplitude == pytest.approx(1e-4)
    assert NOISE_SCENARIO.actuator.u_max == pytest.approx(0.07)
    assert NOISE_SCENARIO.simulation.duration == pytest.approx(5.0)
    c = NOISE_SCENARIO.controller
    assert (c.Gbar, c.Ktsm, c.gamma, c.lam, c.Kd, c.Kp) == (0.0002, 370.0, 0.6, 50.0, 20.0, 100.0)
    assert NOISE_SCENARIO.filter.placement == "none"
    assert NOISE_SCENARIO == NOISE_SCENARIO.updated({k: v for k, v in BASELINE_SETTINGS.items() if k != "source"})


def test_every_placement_and_key(result):
    assert list(result["placements"]) == list(mc.PLACEMENTS)
    assert result["seeds"] == list(range(N_SEEDS))
    assert result["scenario_label"] == "short"
    for p, r in result["placements"].items():
        assert r["source"] == "scenario short"
        assert r["overrides"] == {"filter.placement": p}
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
    assert g["baseline"] == "placement none, scenario short"


def test_default_label_names_the_noise_scenario():
    r = compare_filters(SHORT, seeds=1, placements=["command"], progress=False)
    assert r["placements"]["command"]["source"] == "scenario (unnamed)"
    assert r["goal"]["baseline"] == "placement none, scenario (unnamed)"
    assert NOISE_SCENARIO_LABEL == "thesis noise case (Fig. 3-12b gains)"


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


def test_default_runs_the_scenario_own_settings_only_the_placement_switches(result):
    """Each row is the scenario itself with only filter.placement (and the seed) changed."""
    own = compare._effective(SHORT)
    for p, r in result["placements"].items():
        assert r["settings"] == {**own, "filter.placement": p}
        m = _raw_batch(SHORT, {"filter.placement": p}, range(N_SEEDS))
        for k in ("peak_abs_error_mm", "u_total_variation", "rms_u", "saturated_fraction"):
            np.testing.assert_allclose(r["raw"][k], m[k], rtol=1e-12, err_msg=f"{p} {k}")
        assert len(set(np.round(r["raw"]["u_total_variation"], 12))) > 1, "seeds must differ"


def test_preset_rows_are_their_settings_on_seeds_0_to_n(tuned):
    """Under 'tuned' each row is the preset's keys on top of the scenario, on seeds 0..N-1."""
    for p, r in tuned["placements"].items():
        preset = PLACEMENT_SETTINGS[p]
        changes = {k: v for k, v in preset.items() if k != "source"}
        assert r["source"] == preset["source"]
        assert r["overrides"] == {**changes, "filter.placement": p}
        m = _raw_batch(SHORT, changes, range(N_SEEDS))
        for k in ("peak_abs_error_mm", "u_total_variation", "rms_u", "saturated_fraction"):
            np.testing.assert_allclose(r["raw"][k], m[k], rtol=1e-12, err_msg=f"{p} {k}")
        for k, v in changes.items():                               # the preset's keys ran …
            got = r["settings"][k]
            if k == "filter.initial_covariance":                          # stored as the matrix diag(P_0)
                np.testing.assert_array_equal(np.asarray(got), np.diag(v))
            else:
                assert got == v, (p, k)
        assert r["settings"]["filter.process_noise"] == (                   # … the rest is the scenario's
            preset.get("filter.process_noise", SHORT.filter.process_noise))


def test_presets_change_the_runs_and_the_sources(result, tuned):
    """scenario, thesis and tuned run different gains, so their numbers differ where their settings do."""
    thesis = compare_filters(SHORT, seeds=N_SEEDS, settings="thesis", progress=False, label="short")
    for p in ("feedback", "command", "velocity", "acceleration"):
        assert thesis["placements"][p]["source"] == THESIS_SETTINGS[p]["source"]
        assert thesis["placements"][p]["settings"]["controller.Ktsm"] == THESIS_SETTINGS[p]["controller.Ktsm"]
        assert not np.allclose(_tv(thesis, p), _tv(result, p)), p
        np.testing.assert_allclose(_tv(thesis, p), _tv(tuned, p), rtol=1e-12)
    # the thesis has no Kalman filter: 'thesis' keeps the scenario's own, 'tuned' uses the tuned set
    assert thesis["placements"]["kalman"]["source"] == "scenario short"
    np.testing.assert_allclose(_tv(thesis, "kalman"), _tv(result, "kalman"), rtol=1e-12)
    assert tuned["placements"]["kalman"]["source"].startswith("tuned (seeds 1000-1249)")
    assert not np.allclose(_tv(tuned, "kalman"), _tv(thesis, "kalman"))
    # SHORT's own controller is Fig. 3-12b's, so the none row (and the baseline) is the same run
    assert thesis["placements"]["none"]["source"] == "thesis Fig. 3-12b"
    assert thesis["goal"]["baseline"] == "placement none, thesis Fig. 3-12b"
    np.testing.assert_allclose(_tv(thesis, "none"), _tv(result, "none"), rtol=1e-12)


@pytest.mark.parametrize("settings", [{}, {"kalman": {}}, "scenario"])
def test_no_overrides_means_the_scenario_own_settings(result, settings):
    """{} and an empty entry are honoured as 'no overrides', the same as the 'scenario' preset."""
    r = compare_filters(SHORT, seeds=N_SEEDS, placements=["kalman"], settings=settings, progress=False,
                        label="short")
    assert r["placements"]["kalman"]["source"] == "scenario short"
    assert r["placements"]["kalman"]["overrides"] == {"filter.placement": "kalman"}
    np.testing.assert_allclose(_tv(r, "kalman"), _tv(result, "kalman"), rtol=1e-12)


def test_own_gains_of_the_scenario_are_honoured():
    """A scenario with Ktsm = 50 runs Ktsm = 50 under every placement, and differs from Ktsm = 370."""
    seeds = 2
    a = compare_filters(SHORT.updated({"controller.Ktsm": 50.0, "filter.time_constant": 0.02}), seeds=seeds,
                        progress=False)
    b = compare_filters(SHORT.updated({"controller.Ktsm": 370.0, "filter.time_constant": 0.02}), seeds=seeds,
                        progress=False)
    for p in mc.PLACEMENTS:
        assert a["placements"][p]["settings"]["controller.Ktsm"] == 50.0
        assert b["placements"][p]["settings"]["controller.Ktsm"] == 370.0
        assert a["placements"][p]["settings"]["filter.time_constant"] == 0.02
        assert not np.allclose(_tv(a, p), _tv(b, p)), p
    assert a["goal"]["baseline_settings"]["controller.Ktsm"] == 50.0
    assert a["goal"]["baseline_tv_median"] != pytest.approx(b["goal"]["baseline_tv_median"], rel=1e-6)


def test_baseline_is_the_none_row(result):
    """The baseline is the none placement with the none row's settings, on the same seeds."""
    m = _raw_batch(SHORT, {"filter.placement": "none"}, range(N_SEEDS))
    g = result["goal"]
    assert g["baseline_tv_median"] == pytest.approx(np.median(m["u_total_variation"]), rel=1e-12)
    assert g["baseline_p95_peak_mm"] == pytest.approx(np.percentile(m["peak_abs_error_mm"], 95), rel=1e-12)
    np.testing.assert_allclose(g["baseline_raw_tv"], m["u_total_variation"], rtol=1e-12)
    assert g["baseline_settings"] == result["placements"]["none"]["settings"]
    # SHORT's own controller is Fig. 3-12b's, so here the default baseline is Fig. 3-12b
    assert SHORT.updated(FIG_3_12B) == SHORT
    assert SHORT.updated({k: v for k, v in THESIS_SETTINGS["none"].items() if k != "source"}) == SHORT


def test_baseline_follows_the_none_settings(result):
    """Overriding the none placement moves the baseline with it; leaving none out still runs it."""
    other = compare_filters(SHORT, seeds=N_SEEDS, placements=["none", "command"], progress=False, label="short",
                            settings={"none": {"controller.Gbar": 0.0003, "controller.Ktsm": 150.0}})
    r = other["placements"]["none"]
    assert r["source"] == "user settings on scenario short"
    assert other["goal"]["baseline"] == "placement none, user settings on scenario short"
    assert other["goal"]["baseline_tv_median"] == pytest.approx(r["u_total_variation"]["median"], rel=1e-12)
    assert other["goal"]["baseline_tv_median"] != pytest.approx(result["goal"]["baseline_tv_median"], rel=1e-6)
    assert r["goal"]["tv_ratio"] == pytest.approx(1.0)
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
    res = {"scenario": SHORT.to_dict(), "scenario_label": "synthetic", "seeds": list(range(n)), "runtime_s": 0.0,
           "goal": {"tv_ratio_at_least": 3.0, "p95_peak_below_mm": 0.7, "baseline": "placement none, test",
                    "baseline_tv_median": 10.0, "baseline_p95_peak_mm": 0.8, "met_by": ["kalman"] if meets else []},
           "placements": {"kalman": {"source": "user test", "overrides": {"filter.placement": "kalman"},
                                     "settings": {"filter.placement": "kalman"}, **s}}}
    md = comparison_markdown(res)
    row = next(line for line in md.splitlines() if line.startswith("| kalman |"))
    assert f"| {compare._num(10.0 / tv)}× better (below) |" in row          # every tv here is under 10
    assert ("**met**" in row) is meets and ("not met" in row) is (not meets)


@pytest.mark.parametrize("ratio, is_baseline, words, short", [
    (8.61369, False, "8.614× better than (below) the baseline", "8.614× better (below)"),
    (1 / 2.5241, False, "2.524× worse than (above) the baseline", "2.524× worse (above)"),
    (0.31623, False, "3.162× worse than (above) the baseline", "3.162× worse (above)"),
    (3.0, False, "3.000× better than (below) the baseline", "3.000× better (below)"),
    (1.0, True, "baseline", "baseline"),                               # the baseline row: no ratio
    (1.00004, False, "the same as the baseline", "same"),             # 1.000 to 4 digits, not the baseline
    (1 / 1.00004, False, "the same as the baseline", "same"),
    (float("nan"), False, "no ratio (median TV not finite or 0)", "no ratio"),
    (0.0, False, "no ratio (median TV not finite or 0)", "no ratio"),
])
def test_tv_ratio_words(ratio, is_baseline, words, short):
    """A ratio below 1 prints its inverse as 'worse', so no row reads '0.3162x below' for 3.162 times above."""
    assert compare.tv_ratio_words(ratio, is_baseline) == words
    assert compare.tv_ratio_words(ratio, is_baseline, short=True) == short


def test_rows_say_their_ratio_in_words(result, tmp_path):
    """Each row's goal carries the words the command line prints; only the none row is the baseline."""
    for p, r in result["placements"].items():
        g = r["goal"]
        assert g["is_baseline"] is (p == "none")
        assert g["tv_vs_baseline"] == compare.tv_ratio_words(g["tv_ratio"], p == "none")
    assert result["placements"]["none"]["goal"]["tv_vs_baseline"] == "baseline"
    # the observer on the Fig. 3-12b gains chatters more than the baseline: its words say worse
    obs = result["placements"]["observer"]["goal"]
    assert obs["tv_ratio"] < 1 and obs["tv_vs_baseline"].endswith("× worse than (above) the baseline")
    data = json.loads(open(write_comparison(result, tmp_path / "o")["json"]).read())
    assert data["placements"]["observer"]["goal"]["tv_vs_baseline"] == obs["tv_vs_baseline"]


@pytest.mark.parametrize("x, text", [(1.0, "1.000"), (22.2069, "22.21"), (0.64678, "0.6468"), (7.29, "7.290"),
                                     (1234.4, "1234"), (float("nan"), "none"), (float("inf"), "inf")])
def test_four_significant_digits(x, text):
    assert compare._num(x) == text


def test_markdown_shows_the_verdict_and_source_of_every_row(result, tuned):
    md = comparison_markdown(result)
    g = result["goal"]
    tv = compare._num(g["baseline_tv_median"])
    assert f"baseline (placement none, scenario short, on the same seeds: median {tv} T/m" in md
    assert "Fig. 3-12b" not in md                 # the default run claims no thesis settings …
    assert "Tuned settings were found" not in md  # … and no tuned ones
    assert "| median TV vs the baseline |" in md and "TV ratio" not in md
    for p, r in result["placements"].items():
        row = next(line for line in md.splitlines() if line.startswith(f"| {p} | scenario short |"))
        ratio = r["goal"]["tv_ratio"]
        cell = ("baseline" if p == "none" else f"{compare._num(ratio)}× better (below)" if ratio > 1
                else f"{compare._num(1 / ratio)}× worse (above)")
        assert f"| {cell} |" in row, (p, ratio, row)
        assert f"| {compare._num(r['peak_abs_error_mm']['p95'])} |" in row
        assert ("**met**" in row) is r["goal"]["meets_goal"]
        assert f"- **{p}** (scenario short): the scenario's own settings" in md
    assert "Verdict" in md and "`controller.Ktsm` = 370.0" in md
    md = comparison_markdown(tuned)
    assert "baseline (placement none, thesis Fig. 3-12b," in md
    for p, r in tuned["placements"].items():
        assert next(line for line in md.splitlines() if line.startswith(f"| {p} | {r['source']} |"))
    assert "- **command** (thesis Fig. 3-15b): `controller.Gbar` = 0.0005, `controller.Ktsm` = 100.0" in md
    assert "Tuned settings were found on seeds from 1000 up (each row's settings name them), not on the report " \
           "seeds 0–3" in md


def test_settings_table():
    assert set(PLACEMENT_SETTINGS) == set(mc.PLACEMENTS)
    for p, s in PLACEMENT_SETTINGS.items():
        assert s["source"].startswith(("thesis Fig. ", "tuned (seeds 1000-1249): ",
                                       "tuned (grid on seeds 1000-1039, chosen on 2000-2199): ")), (p, s["source"])
        sc = NOISE_SCENARIO.updated({k: v for k, v in s.items() if k != "source"})
        assert sc.filter.placement == p
    t = THESIS_SETTINGS
    assert (t["none"]["controller.Gbar"], t["none"]["controller.Ktsm"],
            t["none"]["controller.gamma"]) == (0.0002, 370.0, 0.6)
    assert (t["feedback"]["controller.Gbar"], t["feedback"]["controller.Ktsm"]) == (0.001, 400.0)
    assert (t["command"]["controller.Gbar"], t["command"]["controller.Ktsm"]) == (0.0005, 100.0)
    for p in ("velocity", "acceleration"):
        assert (t[p]["controller.Gbar"], t[p]["controller.Ktsm"]) == (0.0005, 150.0)
    assert t["velocity"]["filter.time_constant"] == 0.01 and t["acceleration"]["filter.time_constant"] == 0.005
    assert "kalman" not in t                                   # the thesis has no Kalman filter
    assert PLACEMENT_SETTINGS["kalman"] is compare.TUNED_SETTINGS["kalman"]
    assert SETTINGS_PRESETS == {"scenario": {}, "thesis": THESIS_SETTINGS, "tuned": PLACEMENT_SETTINGS}
    for name, s in compare.TUNED_SETTINGS.items():
        assert s["source"].startswith("tuned (seeds 1000-1249): ") and s["filter.placement"] == "kalman", name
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
    ({"settings": None}, mc.ParameterError, "settings = None: must be a preset name ('scenario', 'thesis', 'tuned')"),
    ({"settings": "thesis-gains"}, mc.ParameterError, "settings = 'thesis-gains': must be one of 'scenario'"),
    ({"settings": [("kalman", {})]}, mc.ParameterError, "must be a preset name"),
    ({"settings": {"kalman": {"controller.Ktsm": 50.0}}, "placements": ["command"]}, mc.ParameterError,
     "settings['kalman'] is given but placement 'kalman' is not run"),
    ({"settings": {"kalman": {"source": ""}}}, mc.ParameterError, "must be a non-empty string"),
    ({"settings": {"kalman": "tuned"}}, mc.ParameterError, "settings['kalman'] = 'tuned': must be a table"),
    ({"label": ""}, mc.ParameterError, "label = '': must be a non-empty string"),
    ({"label": 3}, mc.ParameterError, "label = 3: must be a non-empty string"),
])
def test_bad_arguments(kwargs, error, message):
    import re

    kwargs = {"scenario": SHORT, "progress": False, **kwargs}
    with pytest.raises(error, match=re.escape(message)):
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
        # … of a temp beside it, in the folder staged beside out (moved in whole, see test_hostile.py)
        assert os.path.basename(src).startswith(".tmp-")
        assert os.path.basename(os.path.dirname(src)).startswith(".tmp-out-")
        assert os.path.dirname(os.path.dirname(src)) == str(tmp_path)
    data = json.loads((out / "comparison.json").read_text())
    assert data["seeds"] == [0, 1] and list(data["placements"]) == list(mc.PLACEMENTS)
    assert data["scenario"]["simulation"]["duration"] == pytest.approx(0.3)
    text = capsys.readouterr()
    assert f"2 seeds x {len(mc.PLACEMENTS)} placements" in text.out and text.err == ""
    for p in mc.PLACEMENTS:
        assert p in text.out


def _cli(tmp_path, capsys, name, text, *flags):
    f = tmp_path / name
    f.write_text(text)
    out = tmp_path / ("out-" + name + "".join(flags))
    assert main(["compare-filters", str(f), "--seeds", "2", "--out", str(out), "--quiet", *flags]) == 0
    return json.loads((out / "comparison.json").read_text()), capsys.readouterr().out


def test_cli_default_honours_the_file_gains(tmp_path, capsys):
    """Without flags every row runs the file's own controller and filter settings and says so."""
    runs = {k: _cli(tmp_path, capsys, f"own{k}.toml", _own_toml(k)) for k in (50, 370)}
    for k, (data, out) in runs.items():
        assert data["goal"]["baseline"] == f"placement none, scenario own{k}.toml"
        assert f"baseline: placement none, scenario own{k}.toml" in out
        assert "Fig. 3-12b" not in out
        for p, r in data["placements"].items():
            st = r["settings"]
            assert (st["controller.Ktsm"], st["controller.Gbar"], st["controller.gamma"]) == (k, 0.0004, 0.7)
            assert (st["filter.time_constant"], st["filter.process_noise"], st["filter.placement"]) == (0.02, 1e5, p)
            assert r["source"] == f"scenario own{k}.toml"
            line = next(x for x in out.splitlines() if x.startswith(p + " "))
            assert line.endswith(f"settings: scenario own{k}.toml")
            assert f"p95 peak {r['peak_abs_error_mm']['p95']:#.4g} mm" in line
    for p in mc.PLACEMENTS:
        assert not np.allclose(_tv(runs[50][0], p), _tv(runs[370][0], p)), p


@pytest.mark.slow
def test_cli_each_flag_changes_what_runs(tmp_path, capsys):
    text = _own_toml(50)
    default, _ = _cli(tmp_path, capsys, "s.toml", text)
    thesis, out = _cli(tmp_path, capsys, "s.toml", text, "--settings", "thesis")
    tuned, _ = _cli(tmp_path, capsys, "s.toml", text, "--settings", "tuned")
    low, _ = _cli(tmp_path, capsys, "s.toml", text, "--kalman-low-chatter")
    assert thesis["goal"]["baseline"] == "placement none, thesis Fig. 3-12b"
    assert "baseline: placement none, thesis Fig. 3-12b" in out
    for p, s in THESIS_SETTINGS.items():                      # --settings thesis: the thesis's gains …
        r = thesis["placements"][p]
        assert r["source"] == s["source"] and s["source"] in out
        assert (r["settings"]["controller.Gbar"], r["settings"]["controller.Ktsm"]) == (
            s["controller.Gbar"], s["controller.Ktsm"])
        assert r["settings"]["filter.process_noise"] == 1e5   # … and the file's keys they do not name
        assert not np.allclose(_tv(thesis, p), _tv(default, p)), p
        np.testing.assert_allclose(_tv(tuned, p), _tv(thesis, p), rtol=1e-12)
    assert thesis["placements"]["kalman"]["source"] == "scenario s.toml"
    np.testing.assert_allclose(_tv(thesis, "kalman"), _tv(default, "kalman"), rtol=1e-12)
    # --settings tuned: the tuned Kalman set
    assert tuned["placements"]["kalman"]["source"] == TUNED_SETTINGS["kalman"]["source"]
    assert tuned["placements"]["kalman"]["settings"]["filter.process_noise"] == 5.3e4
    assert not np.allclose(_tv(tuned, "kalman"), _tv(thesis, "kalman"))
    # --kalman-low-chatter: only the Kalman row changes
    lc = TUNED_SETTINGS["kalman-low-chatter"]
    assert low["placements"]["kalman"]["source"] == lc["source"]
    assert low["placements"]["kalman"]["settings"]["filter.process_noise"] == lc["filter.process_noise"]
    assert not np.allclose(_tv(low, "kalman"), _tv(default, "kalman"))
    assert not np.allclose(_tv(low, "kalman"), _tv(tuned, "kalman"))
    for p in ("none", "feedback", "command", "velocity", "acceleration"):
        np.testing.assert_allclose(_tv(low, p), _tv(default, p), rtol=1e-12)
        assert low["placements"][p]["source"] == "scenario s.toml"


def test_cli_help_names_the_settings(capsys):
    assert main(["compare-filters", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "--settings {scenario,thesis,tuned}" in text and "(default: scenario)" in text
    assert "own controller is Fig. 3-12b's: Gbar 0.0002, Ktsm 370" in text
    assert "--kalman-low-chatter" in text


def test_cli_refuses_the_removed_flag(tmp_path, capsys):
    """--thesis-gains changed nothing; it is gone and refused, not silently accepted."""
    f = tmp_path / "s.toml"
    f.write_text(SHORT_TOML)
    assert main(["compare-filters", str(f), "--seeds", "1", "--out", str(tmp_path / "o"), "--quiet",
                 "--thesis-gains"]) == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --thesis-gains" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args, text, message", [
    (["--seeds", "0"], SHORT_TOML, "seeds = 0: must be >= 1"),
    (["--seeds", "-3"], SHORT_TOML, "seeds = -3: must be >= 1"),
    ([], "[controller]\nGbr = 1\n", "unknown key controller.Gbr"),
    ([], "[controler]\nGbar = 1\n", r"unknown section \[controler\]"),
    ([], "[sensor]\nnoise = \"pink\"\n", "sensor.noise = 'pink'"),
    ([], "[controller\nGbar = 1\n", "is not valid TOML"),
    ([], "[simulation]\nduration = 0.301\n", r"simulation.duration = 0.301: must be a whole number"),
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


def test_cli_words_each_ratio_for_a_reader(tmp_path, capsys):
    """The baseline row says 'baseline'; a row chattering more says 'worse', never '0.3162x below'."""
    f = tmp_path / "s.toml"
    f.write_text(SHORT_TOML)
    out = tmp_path / "o"
    assert main(["compare-filters", str(f), "--seeds", "2", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    data = json.loads((out / "comparison.json").read_text())
    lines = {line.split()[0]: line for line in text.splitlines()[1:-1]}
    assert "x below" not in text and "1.000" not in lines["none"]
    assert ", baseline, wall contact" in lines["none"]
    for p, r in data["placements"].items():
        ratio = r["goal"]["tv_ratio"]
        if p != "none":
            factor = ratio if ratio > 1 else 1 / ratio
            word = "better than (below)" if ratio > 1 else "worse than (above)"
            assert f", {factor:#.4g}× {word} the baseline, wall contact" in lines[p], lines[p]


def test_cli_help_says_tuned_changes_the_observer_row(capsys):
    assert main(["compare-filters", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "so the kalman and observer rows change too" in text
    assert "kalman and observer keep the scenario's own" in text
