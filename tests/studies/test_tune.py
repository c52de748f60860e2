"""Automatic tuning: the objective, the constraints, the held-out judgement, tuned.toml and the acceptance run."""

import json
import math
import tomllib

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError
from mrcontrol.scenario import load_scenario
from mrcontrol.studies.tune import (
    DEFAULT_BOUNDS,
    PENALTY,
    REFERENCE_SETS,
    WALL_GOAL,
    _score,
    evaluate_gains,
    scenario_toml,
    seed_sets,
    tune,
    tuning_markdown,
    write_tuning,
)

NOISE = mr.Scenario().updated({"sensor.noise": "uniform", "actuator.u_max": 0.07})
SHORT = NOISE.updated({"simulation.duration": 0.6})


@pytest.fixture(scope="module")
def small():
    """A tiny search: 3 tuning seeds, 4 held-out seeds, 0.6 s runs."""
    return tune(SHORT, seeds=3, validation_seeds=[500, 501, 502, 503], maxiter=1, popsize=2, progress=False)


def test_evaluate_gains_matches_the_batched_runs():
    sets = [REFERENCE_SETS["Fig. 3-12b"], {"controller.Gbar": 0.001}]
    res = evaluate_gains(NOISE.updated({"simulation.duration": 1.0}), sets, seeds=[0, 1, 2, 3])
    for g, r in zip(sets, res):
        b = mr.simulate_batch([NOISE.updated({"simulation.duration": 1.0, **g, "simulation.seed": s})
                               for s in (0, 1, 2, 3)]).metrics
        assert r["p95_peak_abs_error_mm"] == pytest.approx(np.percentile(b["peak_abs_error_mm"], 95))
        assert r["p99_peak_abs_error_mm"] == pytest.approx(np.percentile(b["peak_abs_error_mm"], 99))
        assert r["max_peak_abs_error_mm"] == pytest.approx(np.max(b["peak_abs_error_mm"]))
        assert r["min_wall_clearance_mm"] == pytest.approx(np.min(b["min_wall_clearance_mm"]))
        pk, cl = b["peak_abs_error_mm"], b["min_wall_clearance_mm"]
        assert r["tail_peak_abs_error_mm"] == pytest.approx(np.mean(pk) + 2.3263479 * np.std(pk, ddof=1))
        assert r["tail_wall_clearance_mm"] == pytest.approx(np.mean(cl) - 2.3263479 * np.std(cl, ddof=1))
        assert r["median_u_total_variation"] == pytest.approx(np.median(b["u_total_variation"]))
        assert r["wall_contact_fraction"] == pytest.approx(np.mean(b["wall_contact"]))
        assert r["wall_contact_any"] == bool(np.any(b["wall_contact"]))
    assert res[0]["p95_peak_abs_error_mm"] != pytest.approx(res[1]["p95_peak_abs_error_mm"])


def test_evaluate_gains_in_chunks_equals_one_batch(monkeypatch):
    sc = NOISE.updated({"simulation.duration": 0.4})
    sets = [REFERENCE_SETS["Fig. 3-12b"], {"controller.Gbar": 0.001}]
    whole = evaluate_gains(sc, sets, seeds=[0, 1, 2])
    monkeypatch.setattr("mrcontrol.studies.tune.BATCH_MEMBERS", 4)             # 6 members: a batch of 4, then 2
    assert evaluate_gains(sc, sets, seeds=[0, 1, 2]) == whole
    assert whole[0] != whole[1]


def _r(tail=0.5, diverged=0.0, wall=0.0, clearance=0.2, tv=1.0):
    return {"tail_peak_abs_error_mm": tail, "p95_peak_abs_error_mm": 0.1, "diverged_fraction": diverged,
            "wall_contact_fraction": wall, "tail_wall_clearance_mm": clearance, "median_u_total_variation": tv}


@pytest.mark.parametrize("r, worse_than_feasible", [
    (_r(diverged=0.05), True),
    (_r(wall=0.05, clearance=-0.01), True),
    (_r(wall=0.05, clearance=0.06), True),            # contact on a tuning seed despite the tail's margin
    (_r(clearance=0.049), True),                      # the tail inside the 0.05 mm margin: infeasible
    (_r(tv=1.2), True),
    (_r(tail=float("inf"), diverged=1.0, wall=1.0, clearance=-1.0), True),
    (_r(tail=0.69, clearance=0.05, tv=0.99), False),
])
def test_constraints_are_penalties(r, worse_than_feasible):
    feasible = 0.69
    assert (_score(r, tv_bound=1.0, wall_margin_mm=0.05) > feasible + 1) is worse_than_feasible
    if not worse_than_feasible:
        assert _score(r, 1.0, 0.05) == 0.69 and PENALTY > 10


def test_wall_penalty_grows_with_the_contact_fraction_and_the_shortfall():
    s = [_score(_r(wall=w, clearance=c), 1.0, 0.05) for w, c in ((0.0, 0.04), (0.0, 0.0), (0.02, -0.1), (0.2, -0.1))]
    assert s == sorted(s) and len(set(s)) == 4
    assert s[1] - s[0] == pytest.approx(PENALTY * 0.04)
    assert s[3] - s[2] == pytest.approx(PENALTY * 0.18)
    assert _score(_r(clearance=0.0), 1.0, 0.0) == 0.5           # no margin: a tail at the wall is allowed


def test_seed_sets_default_and_given():
    assert seed_sets(20, 200) == (list(range(20)), list(range(1000, 1200)))
    assert seed_sets([5, 7], [8, 9]) == ([5, 7], [8, 9])


@pytest.mark.parametrize("seeds, held, message", [
    (20, 0, r"validation_seeds = 0: must be >= 1 \(a count N means seeds 1000 … 999 \+ N\)"),
    (0, 200, r"seeds = 0: must be >= 1 \(a count N means seeds 0 … N-1\)"),
    (1001, 200, r"validation_seeds = 1000–1199: overlaps the tuning seeds seeds = 0–1000 in 1 seed"),
    ([1, 3], [3, 5], r"validation_seeds = \[3, 5\]: overlaps .* \(first 3\).* must all lie outside \[1, 3\]"),
    ([1, 1], [2], r"seeds = \[1, 1\]: seed 1 appears more than once"),
    ([0.5], [2], r"seeds\[0\] = 0\.5: must be an integer >= 0"),
])
def test_seed_sets_refused(seeds, held, message):
    with pytest.raises(ParameterError, match=message):
        seed_sets(seeds, held)


@pytest.mark.parametrize("argv, message", [
    (["--validation-seeds", "0"], "--validation-seeds = 0: must be >= 1"),
    (["--seeds", "1001"], "--validation-seeds = 1000–1999: overlaps the tuning seeds --seeds = 0–1000"),
    (["--tv-bound", "0"], "--tv-bound = 0.0: must be a finite number > 0 (T/m)"),
    (["--wall-margin", "-1"], "--wall-margin = -1.0: must be a finite number >= 0 (mm)"),
])
def test_cli_refuses_bad_seed_sets(tmp_path, capsys, argv, message):
    assert main(["tune", "--quiet", "--maxiter", "1", "--out", str(tmp_path / "o"), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_small_search_never_loses_to_its_start(small):
    for k, v in small["gains"].items():
        lo, hi = DEFAULT_BOUNDS[k]
        assert lo <= v <= hi
    t = small["tuning_set"]          # a scenario given: its own gains (all inside the bounds) are the start
    assert small["start"]["search_start"] == {k: SHORT.value(k) for k in DEFAULT_BOUNDS}
    assert t["score"] <= _score(t["start"], t["tv_bound"], small["wall_margin_mm"])
    assert t["tv_bound"] == t["start"]["median_u_total_variation"] and t["tv_bound_from"] == "starting point"
    assert t["tv_bound"] != pytest.approx(t["references"]["Fig. 3-12b"]["median_u_total_variation"])
    assert t["seeds"] == [0, 1, 2] and small["validation"]["seeds"] == [500, 501, 502, 503]


def test_progress_bar_does_not_cut_the_search_short(capsys):
    kw = dict(seeds=2, validation_seeds=[50], maxiter=2, popsize=2)
    quiet = tune(SHORT.updated({"simulation.duration": 0.4}), progress=False, **kw)
    shown = tune(SHORT.updated({"simulation.duration": 0.4}), progress=True, **kw)
    assert shown["evaluations"] == quiet["evaluations"] == 2 * 6 * 3 + 1   # popsize x 6 keys, 3 generations, the start
    assert shown["gains"] == quiet["gains"]
    assert "tune" in capsys.readouterr().err


def test_result_is_judged_on_the_held_out_seeds(small):
    v, t = small["validation"], small["tuning_set"]
    again = evaluate_gains(SHORT, [small["gains"], REFERENCE_SETS["Fig. 3-12b"]], v["seeds"])
    for key in ("p95_peak_abs_error_mm", "wall_contact_fraction", "median_u_total_variation"):
        assert v[key] == pytest.approx(again[0][key])
        assert v["references"]["Fig. 3-12b"][key] == pytest.approx(again[1][key])
    assert v["meets_wall_goal"] == (v["wall_contact_fraction"] <= WALL_GOAL and not v["diverged_any"])
    assert t["p95_peak_abs_error_mm"] == pytest.approx(evaluate_gains(SHORT, [small["gains"]], t["seeds"])[0]
                                                       ["p95_peak_abs_error_mm"])
    assert v["p95_peak_abs_error_mm"] != pytest.approx(t["p95_peak_abs_error_mm"])   # different seeds


def test_dynamics_of_the_tuned_gains(small):
    kd, kp = small["gains"]["controller.Kd"], small["gains"]["controller.Kp"]
    assert small["dynamics"]["natural_frequency_rad_s"] == pytest.approx(math.sqrt(kp))
    assert small["dynamics"]["damping_ratio"] == pytest.approx(kd / (2 * math.sqrt(kp)))


def test_markdown_quotes_held_out_numbers_and_a_missed_wall_goal(small):
    r = json.loads(json.dumps(small))
    v = r["validation"]
    v.update(p95_peak_abs_error_mm=0.61234, wall_contact_fraction=0.03, meets_wall_goal=False)
    r["tuning_set"]["p95_peak_abs_error_mm"] = 0.45678
    md = tuning_markdown(r)
    assert "p95 peak 0.6123 vs" in md and "0.4568" not in md
    assert "**WALL GOAL NOT MET:** 3 % of the held-out seeds (0 of 4) touch the wall" in md
    v.update(wall_contact_fraction=0.0, meets_wall_goal=True)
    assert "**Wall goal met:** 0 % of the held-out seeds (0 of 4)" in tuning_markdown(r)
    assert f"zeta = {small['dynamics']['damping_ratio']:.4g}" in md


def test_tuned_toml_round_trips(small, tmp_path):
    paths = write_tuning(small, tmp_path / "o")
    tuned = SHORT.updated(small["gains"])
    loaded = load_scenario(paths["toml"])
    assert loaded == tuned
    assert loaded.controller.Kp == small["gains"]["controller.Kp"]          # full precision, not 4 digits
    text = (tmp_path / "o" / "tuned.toml").read_text()
    assert set(tomllib.loads(text)) == set(tuned.to_dict())                  # every section is written
    assert "None" not in text and "axes" not in text


def test_toml_emitter_handles_every_shape():
    sc = mr.Scenario().updated({"trajectory.preset": "thesis-2d"}).updated({
        "controller.Kd": [20.0, 0.1 + 0.2], "vessel.direction": [1.0, 1.0], "vessel.point": [0.0, 0.0],
        "simulation.axes": ["x", "z"],
        "filter.initial_covariance": [[1e-8, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-4]],
        "filter.placement": "kalman", "controller.tdc_antiwindup": True, "simulation.seed": 7})
    text = scenario_toml(sc)
    assert "Kd = [20.0, 0.30000000000000004]" in text and "tdc_antiwindup = true" in text
    assert text.count("[[trajectory.segments]]") == len(sc.trajectory.segments)
    assert mr.scenario.scenario_from_dict(tomllib.loads(text)) == sc
    with pytest.raises(ParameterError, match=r"controller.x = \{1\}: cannot be written as TOML"):
        scenario_toml({"controller": {"x": {1}}})


@pytest.mark.parametrize("bounds, message", [
    ({"controller.Gbr": (1e-4, 1e-3)}, "'controller.Gbr' is not tunable"),
    ({"controller.Gbar": (1e-3, 1e-4)}, "low must be below high"),
])
def test_bad_bounds(bounds, message):
    with pytest.raises(ParameterError, match=message):
        tune(NOISE, seeds=2, bounds=bounds, maxiter=1, progress=False)


@pytest.mark.parametrize("margin", [-0.1, float("nan"), True])
def test_bad_wall_margin(margin):
    with pytest.raises(ParameterError, match=r"wall_margin_mm = .*: must be a finite number >= 0 \(mm\)"):
        tune(NOISE, seeds=2, wall_margin_mm=margin, maxiter=1, progress=False)


def test_cli_tune_says_when_the_wall_goal_is_missed(tmp_path, capsys):
    f = tmp_path / "s.toml"        # a vessel barely wider than the bead: every seed touches the wall
    f.write_text('[simulation]\nduration = 0.6\n[sensor]\nnoise = "uniform"\n[actuator]\nu_max = 0.07\n'
                 '[vessel]\nradius = 0.00031\n')
    out = tmp_path / "o"
    assert main(["tune", str(f), "--seeds", "2", "--validation-seeds", "3", "--maxiter", "1", "--quiet",
                 "--tv-bound", "30", "--wall-margin", "0.01", "--out", str(out)]) == 0
    data = json.loads((out / "tuning.json").read_text())
    assert set(data["gains"]) == set(DEFAULT_BOUNDS) and "Fig. 3-12b" in data["validation"]["references"]
    assert data["validation"]["seeds"] == [1000, 1001, 1002] and data["tuning_set"]["seeds"] == [0, 1]
    assert data["tuning_set"]["tv_bound"] == 30.0 and data["wall_margin_mm"] == 0.01
    assert data["tuning_set"]["tv_bound_from"] == "tv_bound"
    assert ("**TV bound:** median u_total_variation <= 30 T/m on the tuning seeds: given (`--tv-bound`"
            in (out / "tuning.md").read_text())
    assert data["validation"]["wall_contact_fraction"] == 1.0 and data["validation"]["meets_wall_goal"] is False
    assert "**WALL GOAL NOT MET:** 100 % of the held-out seeds (3 of 3)" in (out / "tuning.md").read_text()
    printed = capsys.readouterr().out
    assert "on 3 held-out seeds: p95 peak" in printed and "WALL GOAL NOT MET: 100 %" in printed
    assert f"-> {out / 'tuning.md'}, {out / 'tuned.toml'}" in printed
    assert load_scenario(out / "tuned.toml") == load_scenario(f).updated(data["gains"])


@pytest.mark.slow
def test_tune_beats_fig_3_12b_on_held_out_seeds():
    """The issue's acceptance, judged on 1000 held-out seeds: under 70 mT/m with noise, at least as good
    as Fig. 3-12b on peak and chattering and far off its wall-contact rate.

    The 1 % wall goal is not reachable at Fig. 3-12b's chattering (measured 2.6 %, and 0.7 % with
    ``tv_bound=25``); the result must then say so, which ``meets_wall_goal`` carries."""
    r = tune(progress=False)
    v = r["validation"]
    b = v["references"]["Fig. 3-12b"]
    assert v["seeds"] == list(range(1000, 2000)) and r["tuning_set"]["seeds"] == list(range(20))
    assert v["p95_peak_abs_error_mm"] <= b["p95_peak_abs_error_mm"] - 0.1
    assert v["median_u_total_variation"] <= b["median_u_total_variation"]
    assert not v["diverged_any"] and v["wall_contact_fraction"] <= 0.05 < 0.3 <= b["wall_contact_fraction"]
    assert v["meets_wall_goal"] is (v["wall_contact_fraction"] <= WALL_GOAL)
    assert v["p95_peak_abs_error_mm"] < 0.7
