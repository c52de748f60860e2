"""Automatic tuning: the objective, the constraints, and the issue's acceptance run."""

import json

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.cli import main
from mrcontrol.errors import ParameterError
from mrcontrol.tune import DEFAULT_BOUNDS, PENALTY, REFERENCE_SETS, _score, evaluate_gains, tune

NOISE = mr.Scenario().updated({"sensor.noise": "uniform", "actuator.u_max": 0.07})


def test_evaluate_gains_matches_the_batched_runs():
    sets = [REFERENCE_SETS["Fig. 3-12b"], {"controller.Gbar": 0.001}]
    res = evaluate_gains(NOISE.updated({"simulation.duration": 1.0}), sets, seeds=[0, 1, 2])
    for g, r in zip(sets, res):
        b = mr.simulate_batch([NOISE.updated({"simulation.duration": 1.0, **g, "simulation.seed": s})
                               for s in (0, 1, 2)]).metrics
        assert r["p95_peak_abs_error_mm"] == pytest.approx(np.percentile(b["peak_abs_error_mm"], 95))
        assert r["median_u_total_variation"] == pytest.approx(np.median(b["u_total_variation"]))
        assert r["wall_contact_any"] == bool(np.any(b["wall_contact"]))


@pytest.mark.parametrize("r, worse_than_feasible", [
    ({"p95_peak_abs_error_mm": 0.5, "diverged_any": True, "wall_contact_any": False, "median_u_total_variation": 1.0}, True),
    ({"p95_peak_abs_error_mm": 0.5, "diverged_any": False, "wall_contact_any": True, "median_u_total_variation": 1.0}, True),
    ({"p95_peak_abs_error_mm": 0.5, "diverged_any": False, "wall_contact_any": False, "median_u_total_variation": 1.2}, True),
    ({"p95_peak_abs_error_mm": float("inf"), "diverged_any": True, "wall_contact_any": True, "median_u_total_variation": 1.0}, True),
    ({"p95_peak_abs_error_mm": 0.69, "diverged_any": False, "wall_contact_any": False, "median_u_total_variation": 0.99}, False),
])
def test_constraints_are_penalties(r, worse_than_feasible):
    feasible = 0.69
    assert (_score(r, tv_bound=1.0) > feasible + 1) is worse_than_feasible
    if not worse_than_feasible:
        assert _score(r, 1.0) == 0.69 and PENALTY > 10


def test_small_search_never_loses_to_its_start():
    r = tune(NOISE.updated({"simulation.duration": 1.0}), seeds=3, maxiter=2, popsize=2, progress=False)
    for k, v in r["gains"].items():
        lo, hi = DEFAULT_BOUNDS[k]
        assert lo <= v <= hi
    start = _score(r["references"]["Fig. 3-12b"], r["tv_bound"])
    assert r["score"] <= start
    assert r["tv_bound"] == r["references"]["Fig. 3-12b"]["median_u_total_variation"]


@pytest.mark.parametrize("bounds, message", [
    ({"controller.Gbr": (1e-4, 1e-3)}, "'controller.Gbr' is not tunable"),
    ({"controller.Gbar": (1e-3, 1e-4)}, "low must be below high"),
])
def test_bad_bounds(bounds, message):
    with pytest.raises(ParameterError, match=message):
        tune(NOISE, seeds=2, bounds=bounds, maxiter=1, progress=False)


def test_tune_beats_fig_3_12b_on_both():
    """The issue's acceptance: under 70 mT/m with noise, as good as Fig. 3-12b on peak and chattering."""
    r = tune(seeds=20, progress=False)
    b, m = r["references"]["Fig. 3-12b"], r["metrics"]
    assert m["p95_peak_abs_error_mm"] <= b["p95_peak_abs_error_mm"]
    assert m["median_u_total_variation"] <= b["median_u_total_variation"]
    assert not m["diverged_any"] and not m["wall_contact_any"]
    assert m["p95_peak_abs_error_mm"] < 0.7


def test_cli_tune(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('[simulation]\nduration = 0.6\n[sensor]\nnoise = "uniform"\n[actuator]\nu_max = 0.07\n')
    assert main(["tune", str(f), "--seeds", "2", "--maxiter", "1", "--quiet", "--out", str(tmp_path / "o")]) == 0
    data = json.loads((tmp_path / "o" / "tuning.json").read_text())
    assert set(data["gains"]) == set(DEFAULT_BOUNDS) and "Fig. 3-12b" in data["references"]
    assert "Against Fig. 3-12b" in (tmp_path / "o" / "tuning.md").read_text()
    assert "tuned" in capsys.readouterr().out
