"""The README's numbers, read out of README.md and recomputed by the package, at the precision printed.

Every test finds its numbers in the README text with a regex (and fails naming the pattern when the text
is gone), recomputes them (the shared ``reproduced`` fixture, ``compare_filters``, ``simulate_batch``) and
compares them as printed: README "0.288" must be the computed value formatted with 3 decimals, "72 %" the
computed percentage with none. A drift of the code or of the README fails here.
"""

import re
from pathlib import Path

import numpy as np
import pytest

import mrcontrol as mc
from mrcontrol.blocks.filters import Filter
from mrcontrol.presets import NOISE_CASE, PLACEMENT_SETTINGS, TUNED_SETTINGS
from mrcontrol.studies._stats import percentiles
from mrcontrol.studies.filter_comparison import compare_filters
from mrcontrol.studies.reproduce import figure_scenario

README = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
NUM = r"[−-]?\d+(?:\.\d+)?"
MINUS = str.maketrans({"−": "-"})


# --- reading the README --------------------------------------------------------------------------------

def _section(title):
    """The text of the README section ``## title`` (up to the next ``## ``)."""
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", README, re.S | re.M)
    assert m, f"README.md has no section '## {title}'"
    return m.group(1)


def _between(text, start, end):
    """The part of ``text`` from ``start`` up to ``end`` (both must be there)."""
    i = text.find(start)
    assert i >= 0, f"README.md: {start!r} not found"
    j = text.find(end, i)
    assert j >= 0, f"README.md: {end!r} not found after {start!r}"
    return text[i:j]


def _find(pattern, text):
    """The first match of ``pattern`` in ``text`` with its whitespace (line breaks) collapsed."""
    m = re.search(pattern, " ".join(text.split()))
    assert m, f"README.md: no match for {pattern!r}"
    return m


def _table(text):
    """The first Markdown table of ``text``: first cell → {header: cell} (escaped pipes kept)."""
    lines = [ln for ln in text.splitlines() if ln.startswith("|")]
    assert len(lines) > 2, f"README.md: no table in {text[:80]!r}"
    rows = [[c.strip() for c in re.split(r"(?<!\\)\|", ln)[1:-1]] for ln in lines]
    head = rows[0]
    return {r[0]: dict(zip(head, r)) for r in rows[2:]}


def _row(table, first):
    assert first in table, f"README.md: no table row {first!r}; rows are {list(table)}"
    return table[first]


# --- comparing at the printed precision ----------------------------------------------------------------

def _decimals(token):
    token = token.translate(MINUS)
    return len(token.split(".")[1]) if "." in token else 0


def _shown(value, token):
    """``value`` printed with the decimals of the README's ``token``."""
    return f"{value:.{_decimals(token)}f}"


def _check(pairs):
    """Assert every (name, README token, computed value) agrees as printed; list every mismatch."""
    bad = [f"{name}: README {tok}, computed {_shown(v, tok)} ({v!r})" for name, tok, v in pairs
           if _shown(v, tok) != tok.translate(MINUS)]
    assert not bad, "README numbers differ from the computed ones:\n" + "\n".join(bad)


def _numbers(cell):
    """The numbers of a table cell, figure references (``3-4b``) removed."""
    return re.findall(NUM, re.sub(r"\b3-\d+[a-z]?\b", "", cell))


# --- Reproduction of the thesis: the noise-free table -----------------------------------------------------

REPRO = _section("Reproduction of the thesis")
NOISE_FREE = _table(_between(REPRO, "Noise-free figures", "Noise figures ("))
NOISE = _table(_between(REPRO, "Noise figures (", "For 3-12b,"))
PEAK_HOLD = ("transient_peak_mm", "hold_min_mm", "hold_max_mm")


def _metric(fig, key, scale=1.0):
    return lambda t: t[fig]["metrics"][key] * scale


def _ratio(fig, ref, key):
    return lambda t: t[fig]["metrics"][key] / t[ref]["metrics"][key]


# The "ours" cell of each row: what each of its numbers is, in order.
OURS = {fig: [_metric(fig, k) for k in PEAK_HOLD] for fig in ("3-4a", "3-4b", "3-5a", "3-5b", "3-6a", "3-6b")}
OURS |= {
    "3-4c": [_metric("3-4c", "max_abs_u", 1e3), _ratio("3-4c", "3-4b", "max_abs_u")],
    "3-7a": [_metric("3-7a", "transient_peak_mm"), _metric("3-7a", "max_abs_u", 1e3)],
    "3-7c": [_metric("3-7c", "disturbance_peak_mm")],
    "3-8": [_metric("3-8", "transient_peak_mm")],
    **{f: [_metric(f, "windup_excursion_mm")] for f in ("3-10a", "3-10b", "3-10c")},
}


@pytest.mark.parametrize("fig", list(OURS))
def test_noise_free_table_ours(reproduced, fig):
    tokens = _numbers(_row(NOISE_FREE, fig)["ours"])
    assert len(tokens) == len(OURS[fig]), f"{fig}: README 'ours' numbers {tokens}"
    _check([(f"{fig} ours #{i}", tok, get(reproduced[1])) for i, (tok, get) in enumerate(zip(tokens, OURS[fig]))])


def test_noise_free_3_7a_thesis_cell_is_our_3_5b(reproduced):
    # "= 3-5b (0.288, 91.4)": the thesis says 3-7a equals 3-5b; the numbers are our 3-5b's.
    m = _find(rf"= 3-5b \(({NUM}), ({NUM})\)", _row(NOISE_FREE, "3-7a")["thesis"])
    t = reproduced[1]
    _check([("3-5b peak", m.group(1), t["3-5b"]["metrics"]["transient_peak_mm"]),
            ("3-5b max |u| (mT/m)", m.group(2), t["3-5b"]["metrics"]["max_abs_u"] * 1e3)])


def test_noise_free_3_8_hold_equals_3_5b(reproduced):
    assert "hold = 3-5b" in _row(NOISE_FREE, "3-8")["ours"]
    hold = _numbers(_row(NOISE_FREE, "3-5b")["ours"])[1:]          # 3-5b's hold band as printed
    m = reproduced[1]["3-8"]["metrics"]
    _check([("3-8 hold min", hold[0], m["hold_min_mm"]), ("3-8 hold max", hold[1], m["hold_max_mm"])])


# --- Reproduction of the thesis: the noise table -------------------------------------------------------

METRIC_NAMES = {"peak": "peak_abs_error_mm", "transient": "transient_peak_mm", "hold min": "hold_min_mm",
                "hold max": "hold_max_mm"}
TRUE_COL, MEAS_COL = "ours (true error)", "ours (measured, p_d − y)"
# README row → (its figures, how many numbers its two "ours" cells hold)
NOISE_ROWS = {
    "3-11": (["3-11"], 2), "3-12a": (["3-12a"], 18), "3-12b": (["3-12b"], 18), "3-12c": (["3-12c"], 12),
    "3-14a/b, 3-15a/b": (["3-14a", "3-14b", "3-15a", "3-15b"], 4), "3-16a/b": (["3-16a", "3-16b"], 0),
    "3-17a": (["3-17a"], 4), "3-17b": (["3-17b"], 7), "3-18a/b": (["3-18a", "3-18b"], 6), "3-18c": (["3-18c"], 9),
}


def _parts(cell):
    return [p.strip() for p in cell.split("/")] if cell else []


def _targets(figs, metrics, parts):
    """(figure, metric, part) for each part of a cell: one per figure, or one per metric for every figure."""
    if len(figs) > 1 and len(metrics) == 1 and len(parts) == len(figs):
        return [(f, metrics[0], p) for f, p in zip(figs, parts)]
    assert len(parts) == len(metrics), f"{figs}: {len(parts)} values for metrics {metrics}"
    return [(f, m, p) for f in figs for m, p in zip(metrics, parts)]


def _part_pairs(row, fig, metric, part, col):
    """(name, token, value) of one 'median [p5, p95]' part of a cell (``col``: "metrics" or "measured")."""
    if not part:
        return []
    m = re.fullmatch(rf"({NUM})(?: \[({NUM}), ({NUM})\])?", part)
    assert m, f"{fig} {metric}: cannot read {part!r}"
    ranges = row["ranges" if col == "metrics" else "measured_ranges"][metric]
    pairs = [(f"{fig} {col} {metric} median", m.group(1), row[col][metric])]
    if m.group(2):
        pairs += [(f"{fig} {col} {metric} p5", m.group(2), ranges[0]),
                  (f"{fig} {col} {metric} p95", m.group(3), ranges[1])]
    return pairs


def _noise_pairs(table, key):
    figs, _ = NOISE_ROWS[key]
    cells = _row(NOISE, key)
    metrics = [METRIC_NAMES[m.strip()] for m in _parts(cells["metric"])]
    pairs = []
    for header, col in ((TRUE_COL, "metrics"), (MEAS_COL, "measured")):
        parts = _parts(cells[header])
        if parts in ([], ["stable"]):                  # not given, or not a number
            continue
        for fig, metric, part in _targets(figs, metrics, parts):
            pairs += _part_pairs(table[fig], fig, metric, part, col)
    return pairs


@pytest.mark.parametrize("key", list(NOISE_ROWS))
def test_noise_table_ours(reproduced, key):
    pairs = _noise_pairs(reproduced[1], key)
    assert len(pairs) == NOISE_ROWS[key][1], f"{key}: read {[p[:2] for p in pairs]}"
    _check(pairs)


def test_noise_table_stable_rows(reproduced):
    assert _row(NOISE, "3-16a/b")[TRUE_COL] == "stable"
    for fig in NOISE_ROWS["3-16a/b"][0]:
        assert reproduced[1][fig]["metrics"]["diverged_fraction"] == 0.0, fig


VERDICT_DETAIL = {"hold max": {"hold_max_mm"}, "hold min": {"hold_min_mm"}, "hold ends": {"hold_min_mm", "hold_max_mm"}}


@pytest.mark.parametrize("key", list(NOISE_ROWS))
def test_noise_table_verdicts(reproduced, key):
    m = re.fullmatch(r"(pass \(measured\)|pass|FAIL)(?: \((.+)\))?", _row(NOISE, key)["verdict"])
    assert m, f"{key}: cannot read the verdict {_row(NOISE, key)['verdict']!r}"
    expected = {"pass": "pass", "pass (measured)": "pass (measured error)", "FAIL": "FAIL"}[m.group(1)]
    for fig in NOISE_ROWS[key][0]:
        row = reproduced[1][fig]
        assert row["verdict"] == expected, fig
        if m.group(2):                                 # "FAIL (hold max)": the checks that fail
            assert {c["metric"] for c in row["checks"] if not c["passed"]} == VERDICT_DETAIL[m.group(2)], fig


# --- Reproduction of the thesis: the sentences ---------------------------------------------------------

def test_verdict_counts(reproduced):
    m = _find(r"\*\*(\d+) of (\d+) figures pass\*\*, (\d+) more pass only on the error as measured, (\d+) fail",
              REPRO)
    verdicts = [r["verdict"] for r in reproduced[1].values()]
    computed = [verdicts.count("pass"), len(verdicts), verdicts.count("pass (measured error)"), verdicts.count("FAIL")]
    assert [int(g) for g in m.groups()] == computed


def test_3_12b_wall_free_seeds(reproduced):
    m = _find(r"For 3-12b, (\d+) % of the seeds keep \|e\| < 0\.7 mm; 3-12a and 3-12c none", REPRO)
    t = reproduced[1]
    _check([("3-12b wall-free %", m.group(1), 100 * t["3-12b"]["metrics"]["wall_free_fraction"])])
    assert t["3-12a"]["metrics"]["wall_free_fraction"] == 0.0
    assert t["3-12c"]["metrics"]["wall_free_fraction"] == 0.0


def test_3_7b_second_peak(reproduced):
    m = _find(rf"3-7b shows the second peak at t = 1 s \(({NUM}) mm against ({NUM}) mm without the step\)", REPRO)
    t = reproduced[1]
    _check([("3-7b disturbance peak", m.group(1), t["3-7b"]["metrics"]["disturbance_peak_mm"]),
            ("3-5b disturbance peak", m.group(2), t["3-5b"]["metrics"]["disturbance_peak_mm"])])


def test_3_17a_sentence(reproduced):
    m = _find(rf"the loop oscillates \(({NUM}) mm\); with T_c = ({NUM}) s it gives\s+({NUM}) mm", REPRO)
    tc = float(m.group(2))
    runs = mc.simulate_batch([figure_scenario("3-17a", seed=s).updated({"filter.time_constant": tc})
                              for s in range(reproduced[1]["3-17a"]["seeds"])])
    _check([("3-17a transient, T_c = 0.01 s", m.group(1), reproduced[1]["3-17a"]["metrics"]["transient_peak_mm"]),
            (f"3-17a transient, T_c = {tc:g} s", m.group(3), float(np.median(runs.metrics["transient_peak_mm"])))])


def test_2d_paragraph(reproduced):
    m = _find(rf"no wall contact with drag \+20 % \(minimum clearance ({NUM}) mm; peak ({NUM}) mm against ({NUM}) mm "
              rf"without\), and with noise the largest error over seeds is ({NUM}) \[({NUM}), ({NUM})\] mm "
              rf"\(thesis 0\.6 mm\) with ({NUM}) % of the samples saturated", REPRO)
    t = reproduced[1]
    drag, nominal, noise = t["3-19a-c"]["metrics"], t["3-19-nominal"]["metrics"], t["3-19d-f"]
    assert drag["wall_contact"] is False
    _check([("3-19a-c clearance", m.group(1), drag["min_wall_clearance_mm"]),
            ("3-19a-c peak", m.group(2), drag["peak_abs_error_mm"]),
            ("3-19 nominal peak", m.group(3), nominal["peak_abs_error_mm"]),
            ("3-19d-f peak median", m.group(4), noise["metrics"]["peak_abs_error_mm"]),
            ("3-19d-f peak p5", m.group(5), noise["ranges"]["peak_abs_error_mm"][0]),
            ("3-19d-f peak p95", m.group(6), noise["ranges"]["peak_abs_error_mm"][1]),
            ("3-19d-f saturated %", m.group(7), 100 * noise["metrics"]["saturated_fraction"])])


# --- Filter placements under noise ---------------------------------------------------------------------

FILTERS = _section("Filter placements under noise")
N_SEEDS = int(_find(r"With `--settings tuned`, seeds 0–(\d+):", FILTERS).group(1)) + 1
TUNED_TABLE = _table(_between(FILTERS, "| placement |", "With the default"))
PLACEMENT_ROWS = {"none": "none", "feedback (location 1)": "feedback", "command (location 2)": "command",
                  "velocity": "velocity", "acceleration": "acceleration", "kalman": "kalman",
                  "observer": "observer"}


@pytest.fixture(scope="module")
def tuned():
    return compare_filters(seeds=N_SEEDS, settings="tuned", progress=False)


@pytest.fixture(scope="module")
def default():
    return compare_filters(seeds=N_SEEDS, progress=False)


def _bare(cell):
    return cell.replace("**", "").removesuffix("×").removesuffix(" %").strip()


@pytest.mark.parametrize("name", list(PLACEMENT_ROWS))
def test_tuned_table(tuned, name):
    cells, r = _row(TUNED_TABLE, name), tuned["placements"][PLACEMENT_ROWS[name]]
    assert r["source"].startswith(cells["settings"].removesuffix(")")), (cells["settings"], r["source"])
    assert cells["wall contact"].replace("**", "").endswith(" %")
    ratio = cells["median TV vs the baseline"].replace("**", "")
    assert (ratio == "baseline") is (PLACEMENT_ROWS[name] == "none") is r["goal"]["is_baseline"], ratio
    word = "better (below)" if r["goal"]["tv_ratio"] > 1 else "worse (above)"
    assert ratio == "baseline" or ratio.endswith(f"× {word}"), (ratio, r["goal"]["tv_ratio"])
    factor = r["goal"]["tv_ratio"] if r["goal"]["tv_ratio"] > 1 else 1 / r["goal"]["tv_ratio"]
    _check([(f"{name} p95 peak", _bare(cells["p95 peak (mm)"]), r["peak_abs_error_mm"]["p95"]),
            (f"{name} median TV", _bare(cells["median TV (T/m)"]), r["u_total_variation"]["median"]),
            (f"{name} wall contact %", _bare(cells["wall contact"]), 100 * r["wall_contact_rate"])]
           + ([] if ratio == "baseline" else [(f"{name} TV ratio", ratio.split("×")[0], factor)]))


@pytest.mark.slow
@pytest.mark.parametrize("placement", ["feedback", "command", "velocity", "acceleration", "kalman", "observer"])
def test_default_settings_sentence(default, placement):
    text = _find(r"With the default \(every placement on the Fig\. 3-12b gains\) the p95 peak and median TV "
                 r"are: (.*?)\. No placement meets the goal on those gains", FILTERS).group(1)
    m = _find(rf"\b{placement} ({NUM}) mm, ({NUM}) T/m", text)
    r = default["placements"][placement]
    _check([(f"{placement} p95 peak", m.group(1), r["peak_abs_error_mm"]["p95"]),
            (f"{placement} median TV", m.group(2), r["u_total_variation"]["median"])])
    assert default["goal"]["met_by"] == []


def _kalman_p95(q, n_seeds):
    """p95 over seeds of the peak |e|: default (Fig. 3-5b) gains, the noise case, Kalman with q."""
    sc = mc.Scenario().updated({**NOISE_CASE, "filter.placement": "kalman", "filter.process_noise": q})
    runs = mc.simulate_batch([sc.updated({"simulation.seed": s}) for s in range(n_seeds)])
    return percentiles(runs.metrics["peak_abs_error_mm"], (95,))[0]


def test_kalman_process_noise_sentence():
    m = _find(rf"The default q = (\S+) m²/s⁵ keeps the p95 peak at ({NUM}) mm with the default \(Fig\. 3-5b\) gains "
              rf"under noise and (\d+) mT/m, seeds 0–(\d+) \(q = (\S+) lags: ({NUM}) mm\)", FILTERS)
    q_default, q_low, n = float(m.group(1)), float(m.group(5)), int(m.group(4)) + 1
    assert Filter().process_noise == q_default
    assert NOISE_CASE["actuator.u_max"] * 1e3 == pytest.approx(float(m.group(3)))
    _check([(f"p95 peak, q = {q_default:g}", m.group(2), _kalman_p95(q_default, n)),
            (f"p95 peak, q = {q_low:g}", m.group(6), _kalman_p95(q_low, n))])


def test_low_chatter_sentence():
    m = _find(rf"\(`--settings tuned --kalman-low-chatter`\) cuts it ({NUM})× but its p95 peak is ({NUM}) mm", FILTERS)
    settings = {"none": PLACEMENT_SETTINGS["none"], "kalman": TUNED_SETTINGS["kalman-low-chatter"]}
    r = compare_filters(seeds=N_SEEDS, settings=settings, placements=["kalman"], progress=False)["placements"]["kalman"]
    _check([("low-chatter TV ratio", m.group(1), r["goal"]["tv_ratio"]),
            ("low-chatter p95 peak", m.group(2), r["peak_abs_error_mm"]["p95"])])


def test_kalman_sentence_on_the_tuned_run(tuned):
    m = _find(rf"Of the thesis's placements and the Kalman estimator, the Kalman estimator keeps every seed off "
              rf"the wall and cuts the chattering ({NUM})×", FILTERS)
    rates = {p: r["wall_contact_rate"] for p, r in tuned["placements"].items()}
    assert [p for p, rate in rates.items() if rate == 0.0] == ["kalman", "observer"]
    assert tuned["goal"]["met_by"] == ["observer"]               # "is met only by the disturbance observer"
    _check([("kalman TV ratio", m.group(1), tuned["placements"]["kalman"]["goal"]["tv_ratio"])])


# --- Beyond the thesis's cases: compare-filters on the 2-D path ----------------------------------------

BEYOND = _table(_section("Beyond the thesis's cases"))
TWO_D = "`compare-filters` on the 45° thesis-2d path"


def _beyond_row(prefix):
    rows = [k for k in BEYOND if k.startswith(prefix)]
    assert len(rows) == 1, f"README.md: {len(rows)} rows of 'Beyond the thesis's cases' start with {prefix!r}"
    return rows[0], BEYOND[rows[0]]["result"]


def test_compare_filters_on_the_2d_path():
    scenario_cell, cell = _beyond_row(TWO_D)
    n = int(_find(r"its own Fig\. 3-5b gains, ±0\.1 mm, 70 mT/m, seeds 0–(\d+)$", scenario_cell).group(1)) + 1
    m = _find(rf"none: p95 peak ({NUM}) mm, TV ({NUM}) T/m; kalman ({NUM}) mm, TV ({NUM}) T/m \(({NUM})× less\), "
              r"no wall contact; feedback, command and velocity touch the wall in every seed", cell)
    sc = figure_scenario("3-19-nominal").updated(NOISE_CASE)            # the thesis-2d path, 45° vessel, 1.5 s
    assert sc.trajectory == mc.Scenario().updated({"trajectory.preset": "thesis-2d"}).trajectory
    assert sc.controller == mc.Scenario().controller                      # the Fig. 3-5b gains
    p = compare_filters(sc, seeds=n, progress=False)["placements"]
    _check([("none p95 peak", m.group(1), p["none"]["peak_abs_error_mm"]["p95"]),
            ("none median TV", m.group(2), p["none"]["u_total_variation"]["median"]),
            ("kalman p95 peak", m.group(3), p["kalman"]["peak_abs_error_mm"]["p95"]),
            ("kalman median TV", m.group(4), p["kalman"]["u_total_variation"]["median"]),
            ("kalman TV ratio", m.group(5), p["kalman"]["goal"]["tv_ratio"])])
    assert p["none"]["wall_contact_rate"] == 0.0 and p["kalman"]["wall_contact_rate"] == 0.0
    assert [p[k]["wall_contact_rate"] for k in ("feedback", "command", "velocity")] == [1.0, 1.0, 1.0]


def test_every_table_row_is_checked():
    # a row added to a README table needs its numbers checked here
    assert set(NOISE_FREE) == set(OURS)
    assert set(NOISE) == set(NOISE_ROWS)
    assert set(TUNED_TABLE) == set(PLACEMENT_ROWS)
