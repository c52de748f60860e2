"""mrcontrol.presets: one home for the gain sets, read from the thesis's figures (thesis_results.json)."""

import pytest

import mrcontrol as mr
from mrcontrol import presets
from mrcontrol.studies import analysis_report, filter_comparison, tune
from mrcontrol.studies.reproduce import figure_scenario, thesis_figures

FIG_3_12 = ("3-12a", "3-12b", "3-12c")


def _json_scenario(fig_id):
    return next(f for f in thesis_figures()["figures"] if f["id"] == fig_id)["scenario"]


def test_the_old_names_are_the_presets_objects():
    for name in ("NOISE_SCENARIO", "NOISE_SCENARIO_LABEL", "BASELINE_SETTINGS", "THESIS_SETTINGS", "TUNED_SETTINGS",
                 "PLACEMENT_SETTINGS", "SETTINGS_PRESETS"):
        assert getattr(filter_comparison, name) is getattr(presets, name), name
    assert tune.REFERENCE_SETS is presets.REFERENCE_SETS
    assert analysis_report.NOISE_SETTINGS is presets.NOISE_SETTINGS
    assert analysis_report.THESIS_GBARS is presets.THESIS_GBARS
    assert mr.presets is presets


@pytest.mark.parametrize("fig", FIG_3_12)
def test_fig_3_12_sets_of_tune_compare_and_the_json_agree(fig):
    """Figs. 3-12a/b/c: tune's reference set, the JSON's scenario and (3-12b) compare's baseline run the same gains."""
    ref = tune.REFERENCE_SETS[f"Fig. {fig}"]
    json_gains = {k: v for k, v in _json_scenario(fig).items() if k.startswith("controller.")}
    assert json_gains and all(ref[k] == v for k, v in json_gains.items())
    assert {k: ref[k] for k in json_gains} == presets.figure_settings(fig)
    # the common gains the JSON leaves to the defaults are the ones tune states
    assert figure_scenario(fig).updated(ref) == figure_scenario(fig)
    if fig == "3-12b":
        base = filter_comparison.BASELINE_SETTINGS
        assert base is filter_comparison.THESIS_SETTINGS["none"] is filter_comparison.PLACEMENT_SETTINGS["none"]
        assert all(base[k] == v for k, v in ref.items())
        sc = filter_comparison.NOISE_SCENARIO
        assert sc.controller.Gbar == ref["controller.Gbar"] and sc.controller.Ktsm == ref["controller.Ktsm"]
        assert sc.sensor.noise == _json_scenario(fig)["sensor.noise"]
        assert sc.sensor.amplitude == _json_scenario(fig)["sensor.amplitude"]


@pytest.mark.parametrize("placement, fig", [("feedback", "3-15a"), ("command", "3-15b"), ("velocity", "3-17a"),
                                            ("acceleration", "3-18c")])
def test_compare_filter_sets_are_their_figures(placement, fig):
    s = presets.THESIS_SETTINGS[placement]
    assert s["source"].startswith(f"thesis Fig. {fig}")
    noisy = {k: v for k, v in _json_scenario(fig).items() if not k.startswith("sensor.")}
    assert all(s[k] == v for k, v in noisy.items())
    assert figure_scenario(fig).updated({k: v for k, v in s.items() if k != "source"}) == figure_scenario(fig)


def test_thesis_gbars_are_figs_3_4b_and_c():
    assert presets.THESIS_GBARS == (0.003, 0.004)
    assert presets.THESIS_GBARS == tuple(_json_scenario(f)["controller.Gbar"] for f in ("3-4b", "3-4c"))


def test_noise_settings_are_the_placement_settings_without_labels():
    assert set(presets.NOISE_SETTINGS) == set(presets.PLACEMENT_SETTINGS)
    for p, s in presets.NOISE_SETTINGS.items():
        assert {**s, "source": presets.PLACEMENT_SETTINGS[p]["source"], "filter.placement": p} == \
            presets.PLACEMENT_SETTINGS[p]


def test_unknown_names_are_refused():
    with pytest.raises(mr.UnknownKeyError, match="3-99"):
        presets.figure_settings("3-99")
    with pytest.raises(mr.UnknownKeyError, match="'best'"):
        presets.preset("best", "none")
    assert presets.preset("tuned", "kalman") is presets.TUNED_SETTINGS["kalman"]
