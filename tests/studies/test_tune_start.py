"""``mrcontrol tune FILE``: the file's own settings are the starting point, the report names the file, the
held-out table has the file as given, and the TV bound is the file's; without a file, the thesis's."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.cli import main
from mrcontrol.scenario import load_scenario
from mrcontrol.studies.tune import (
    DEFAULT_BOUNDS,
    NOISE_CASE,
    REFERENCE_SETS,
    _printable,
    _score,
    tune,
    tuning_markdown,
    write_tuning,
)
from mrcontrol.studies.tune_report import _code

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "scenarios"
TUNING, HELD = [0, 1, 2], [500, 501, 502, 503]
#: heavy-bead.toml made cheap and noisy, with a K_tsm of none of the thesis's sets (120 in the file, 250, 370
#: and 150 in Figs. 3-12a/b/c).
CHANGES = {"duration = 5.0": "duration = 0.6", 'noise = "none"': 'noise = "uniform"', "Ktsm = 120.0": "Ktsm = 200.0"}
#: A name that is not UTF-8 (Latin-1 é), as the command line hands it over (surrogate escapes).
NAME = os.fsdecode(b"heavy caf\xe9.toml")


def _file(directory, source="heavy-bead.toml", changes=CHANGES, name=NAME):
    text = (EXAMPLES / source).read_text()
    for old, new in changes.items():
        assert old in text
        text = text.replace(old, new)
    path = os.path.join(directory, name)
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return path


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    """A tiny search from the file: 3 tuning seeds, 4 held-out seeds, 0.6 s runs; its tuning.md."""
    path = _file(str(tmp_path_factory.mktemp("own")))
    sc = load_scenario(path)
    r = tune(sc, seeds=TUNING, validation_seeds=HELD, maxiter=1, popsize=2, progress=False, source=path)
    paths = write_tuning(r, os.path.join(os.path.dirname(path), "out"))
    return {"scenario": sc, "r": r, "md": Path(paths["md"]).read_text(encoding="utf-8"), "paths": paths,
            "path": path}


def _metrics(scenario, seeds, gains=None):
    """Per-seed metrics of ``scenario`` (with ``gains``) from the public batched runner."""
    return mr.simulate_batch([scenario.updated({**(gains or {}), "simulation.seed": s}) for s in seeds]).metrics


def _row(md, name):
    rows = [line for line in md.splitlines() if line.startswith(f"| {name} |")]
    assert len(rows) == 1, md
    return [cell.strip() for cell in rows[0].strip("|").split("|")][1:]


def test_the_report_names_the_file(own):
    assert own["r"]["start"]["file"] == os.fsencode(own["path"]).decode("utf-8", errors="replace")
    assert own["r"]["start"]["file"].endswith("heavy caf\ufffd.toml")
    assert f"Scenario: `{own['r']['start']['file']}`. Its own settings are the **starting point**" in own["md"]
    data = json.loads(Path(own["paths"]["json"]).read_text(encoding="utf-8"))
    assert data["start"]["file"].endswith("heavy caf\ufffd.toml")


def test_the_starting_point_row_is_the_file_on_the_held_out_seeds(own):
    sc, r = own["scenario"], own["r"]
    m = _metrics(sc, HELD)                                        # the file as given, run independently
    peak = m["peak_abs_error_mm"]
    want = [np.percentile(peak, 95), np.percentile(peak, 99), np.median(peak), np.median(m["u_total_variation"]),
            np.median(m["rms_u"]) * 1e3, np.median(m["saturated_fraction"])]
    wall, div = np.mean(m["wall_contact"]), np.mean(m["diverged"])
    v = r["validation"]["start"]
    assert v["seeds"] == HELD
    assert [v["p95_peak_abs_error_mm"], v["median_u_total_variation"], v["wall_contact_fraction"]] == \
        pytest.approx([want[0], want[3], wall])
    cells = _row(own["md"], "starting point")
    keys = list(DEFAULT_BOUNDS)
    assert cells[:len(keys)] == [format(sc.value(k), ".4g") for k in keys]
    assert cells[keys.index("controller.Ktsm")] == "200"
    assert cells[len(keys):] == [format(x, ".4g") for x in want] + [format(100 * x, ".4g") + " %" for x in (wall, div)]
    assert _row(own["md"], "Fig. 3-12b")[len(keys):] != cells[len(keys):]


def test_the_tv_bound_is_the_starting_points(own):
    sc, r, t = own["scenario"], own["r"], own["r"]["tuning_set"]
    bound = float(np.median(_metrics(sc, TUNING)["u_total_variation"]))
    thesis = float(np.median(_metrics(sc, TUNING, REFERENCE_SETS["Fig. 3-12b"])["u_total_variation"]))
    assert t["tv_bound"] == pytest.approx(bound) and t["tv_bound_from"] == "starting point"
    assert abs(bound / thesis - 1) > 0.5                            # the file's bound, far from the thesis's
    assert (f"**TV bound:** median u_total_variation <= {bound:.4g} T/m on the tuning seeds: the starting "
            "point's own median there" in own["md"])
    assert f"<= {thesis:.4g} T/m" not in own["md"]
    assert r["start"]["search_start"] == {k: sc.value(k) for k in DEFAULT_BOUNDS}      # all inside the bounds
    assert t["score"] <= _score(t["start"], t["tv_bound"], r["wall_margin_mm"])       # never worse than the start


def test_the_verdict_is_against_the_starting_point(own):
    v = own["r"]["validation"]
    assert (f"Against the starting point on the same held-out seeds: p95 peak {v['p95_peak_abs_error_mm']:.4g} "
            f"vs {v['start']['p95_peak_abs_error_mm']:.4g} mm" in own["md"])
    assert "Against Fig. 3-12b" not in own["md"]


@pytest.mark.parametrize("p95, tv, gains_scale, says", [
    (1.0, 1.0, 1 + 1e-15, "The search kept the starting point (to 9 digits): no other candidate scored better "
                          "on the tuning seeds. Against the starting point on the same held-out seeds: p95 peak "
                          "0.5 vs 0.5 mm (equal), chattering equal, wall contact 0 % vs 0 %. **At least as good"),
    (1.2, 0.5, 1.1, "p95 peak 0.6 vs 0.5 mm (0.1 mm worse), chattering 2x lower, wall contact 0 % vs 0 %. "
                    "**Not better on both.**"),
    (0.8, 1.25, 1.1, "p95 peak 0.4 vs 0.5 mm (0.1 mm better), chattering 1.25x higher"),
])
def test_verdict_wording(own, p95, tv, gains_scale, says):
    r = json.loads(json.dumps(own["r"]))
    v, s = r["validation"], r["start"]
    for m in (v, v["start"]):
        m.update(p95_peak_abs_error_mm=0.5, median_u_total_variation=4.0, wall_contact_fraction=0.0)
    v.update(p95_peak_abs_error_mm=0.5 * p95, median_u_total_variation=4.0 * tv)
    r["gains"] = {k: x * gains_scale for k, x in s["gains"].items()}
    md = tuning_markdown(r)
    assert says in md
    assert ("The search kept" in md) is (gains_scale < 1.01)


def test_without_a_file_the_thesis_settings_stay(monkeypatch):
    monkeypatch.setattr("mrcontrol.studies.tune.NOISE_CASE", {**NOISE_CASE, "simulation.duration": 0.4})
    r = tune(seeds=2, validation_seeds=[50, 51], maxiter=0, popsize=1, progress=False)
    t, v = r["tuning_set"], r["validation"]
    assert r["start"] is None and "start" not in v and "start" not in t
    assert t["tv_bound_from"] == "Fig. 3-12b"
    assert t["tv_bound"] == t["references"]["Fig. 3-12b"]["median_u_total_variation"]
    assert t["score"] <= _score(t["references"]["Fig. 3-12b"], t["tv_bound"], r["wall_margin_mm"])
    md = tuning_markdown(r)
    assert "Scenario: the thesis's noise case (70 mT/m); the search started from Fig. 3-12b's gains" in md
    assert f"<= {t['tv_bound']:.4g} T/m on the tuning seeds: Fig. 3-12b's median there" in md
    assert "| starting point |" not in md and "Against Fig. 3-12b on the same held-out seeds" in md


@pytest.fixture(scope="module")
def observer(tmp_path_factory):
    """observer.toml (G-bar = 0.0041 and K_p = 3200, outside the default bounds), 0.4 s runs."""
    path = _file(str(tmp_path_factory.mktemp("obs")), "observer.toml", {"duration = 5.0": "duration = 0.4"},
                 "observer.toml")
    return load_scenario(path), path


@pytest.mark.parametrize("bounds, start, md", [
    (None, (0.0041, 3200.0),
     "(the default search bounds widened to hold them: Gbar to [5e-05, 0.0041], Kp to [10, 3200])"),
    (DEFAULT_BOUNDS, (0.003, 1600.0), "(moved into the search bounds: Gbar = 0.0041 -> 0.003, Kp = 3200 -> 1600)"),
])
def test_a_start_outside_the_bounds(observer, bounds, start, md):
    sc, path = observer
    r = tune(sc, seeds=2, validation_seeds=[50], bounds=bounds, maxiter=0, popsize=1, progress=False, source=path)
    s, t = r["start"], r["tuning_set"]
    assert (s["search_start"]["controller.Gbar"], s["search_start"]["controller.Kp"]) == start
    assert s["gains"]["controller.Kp"] == 3200.0 and (s["widened"] == {}) is (bounds is not None)
    text = tuning_markdown(r)
    assert md in text
    assert _row(text, "starting point")[:6] == ["0.0041", "50", "0.6", "50", "30", "3200"]    # as given
    if bounds is None:                       # the file's own gains in reach: never worse than them
        assert t["score"] <= _score(t["start"], t["tv_bound"], r["wall_margin_mm"])


def test_a_per_axis_start_is_searched_from_its_mean():
    sc = mr.Scenario().updated({"trajectory.preset": "thesis-2d"}).updated(
        {**NOISE_CASE, "controller.Kd": [20.0, 30.0], "simulation.duration": 0.3})
    r = tune(sc, seeds=2, validation_seeds=[50], maxiter=0, popsize=1, progress=False)
    assert r["start"]["search_start"]["controller.Kd"] == 25.0 and r["start"]["file"] is None
    md = tuning_markdown(r)
    assert "Scenario: the scenario given (no file named). Its own settings are the **starting point**" in md
    assert "(a per-axis gain by its mean: Kd = [20, 30] -> 25)" in md
    assert _row(md, "starting point")[4] == "[20, 30]"


def test_cli_tune_file_is_the_starting_point(tmp_path):
    path = _file(str(tmp_path), name="s.toml")
    out = tmp_path / "o"
    assert main(["tune", path, "--seeds", "2", "--validation-seeds", "2", "--maxiter", "0", "--quiet",
                 "--out", str(out)]) == 0
    data = json.loads((out / "tuning.json").read_text())
    t, v = data["tuning_set"], data["validation"]
    assert t["tv_bound_from"] == "starting point" and t["tv_bound"] == t["start"]["median_u_total_variation"]
    assert v["start"]["seeds"] == [1000, 1001]
    assert v["start"]["p95_peak_abs_error_mm"] == pytest.approx(
        np.percentile(_metrics(load_scenario(path), [1000, 1001])["peak_abs_error_mm"], 95))
    assert "| starting point | 0.001 | 200 |" in (out / "tuning.md").read_text()


@pytest.mark.parametrize("name, printed", [
    (b"caf\xe9.toml", "caf\ufffd.toml"),                  # Latin-1 bytes
    (os.fsdecode(b"caf\xe9.toml"), "caf\ufffd.toml"),     # the same, as argv hands it over
    ("café.toml", "café.toml"),
    (Path("dir") / "s.toml", os.path.join("dir", "s.toml")),
    ("two\nlines.toml", "two\ufffdlines.toml"),           # a control character would break the markdown line
])
def test_printable_name(name, printed):
    assert _printable(name) == printed
    _printable(name).encode("utf-8")                      # no surrogate left: writable as UTF-8


@pytest.mark.parametrize("text, span", [
    ("s.toml", "`s.toml`"),
    ("a`b.toml", "``a`b.toml``"),
    ("`s.toml", "`` `s.toml ``"),
])
def test_file_name_as_a_code_span(text, span):
    assert _code(text) == span


def test_cli_tune_names_the_file(tmp_path, capsys):
    path = _file(str(tmp_path))                                   # NAME: not UTF-8
    out = tmp_path / "o"
    assert main(["tune", path, "--seeds", "2", "--validation-seeds", "2", "--maxiter", "0", "--quiet",
                 "--out", str(out)]) == 0
    md = (out / "tuning.md").read_text(encoding="utf-8")
    assert f"Scenario: `{_printable(path)}`." in md and _printable(path).endswith("heavy caf\ufffd.toml")
    data = json.loads((out / "tuning.json").read_text())
    v, t = data["validation"], data["tuning_set"]
    printed = capsys.readouterr().out
    assert f"p95 peak {v['p95_peak_abs_error_mm']:.4g} mm (start {v['start']['p95_peak_abs_error_mm']:.4g})" in printed
    assert f"(start {v['start']['median_u_total_variation']:.4g}; bound {t['tv_bound']:.4g}, starting point)" in printed
