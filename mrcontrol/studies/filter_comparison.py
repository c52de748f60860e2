"""Compare the filter placements of §3.4 (and a Kalman estimator) on one noisy scenario over many seeds.

:func:`compare_filters` runs a scenario once per placement (``none``, ``feedback``, ``command``,
``velocity``, ``acceleration``, ``kalman``, ``observer``) over the noise seeds ``0 … N-1`` (the same seeds for every
placement), with one :func:`~mrcontrol.batch.simulate_batch` call per placement. It reports per
placement, over the seeds:

* ``peak_abs_error_mm``: median and 95th percentile;
* ``u_total_variation`` (Σ|Δu*|, the chattering measure), ``rms_u`` and ``saturated_fraction``:
  median and the 5–95 % range;
* the wall-contact rate (fraction of seeds with max |e| >= 0.7 mm) and the diverged rate;
* the goal verdict: the ratio of the **baseline**'s median total variation to the placement's (above 1:
  the placement chatters less, below 1: more; :func:`tv_ratio_words` says which in words), and
  whether it is at least :data:`GOAL_TV_RATIO` (3) while the 95th-percentile peak error stays under
  :data:`GOAL_PEAK_MM` (0.7 mm, the wall). The baseline is the ``none`` placement with the settings the
  ``none`` row gets (run even when ``none`` is not among the placements), on the same scenario and seeds.

Percentiles are numpy's default (linear interpolation between order statistics); rates are plain
fractions of the seeds.

**Which settings run.** By default (``settings="scenario"``) every placement runs the scenario's own
controller and filter settings (gains, ``filter.time_constant``, ``filter.process_noise``, …); only
``filter.placement`` and the seed change. The presets of :data:`SETTINGS_PRESETS` (their home is
:mod:`mrcontrol.presets`; this module re-exports them under their old names) replace them per
placement only when asked for: ``"thesis"`` uses the thesis's gain set for each placement it gives one for
(:data:`THESIS_SETTINGS`: Figs. 3-12b, 3-15a, 3-15b, 3-17a, 3-18c; the Kalman estimator, which the thesis
lacks, keeps the scenario's own), ``"tuned"`` adds the tuned Kalman set and the tuned disturbance observer's
(:data:`PLACEMENT_SETTINGS`), so under ``"tuned"`` the ``kalman`` and ``observer`` rows change too. A
preset sets only the keys it names; every other key is the scenario's. Every row records where its
settings came from (``source``), the keys that were replaced (``overrides``) and every controller and
filter value that ran (``settings``).

The default scenario, :data:`NOISE_SCENARIO`, is the thesis's noise case: uniform measurement noise of
±0.1 mm (``sensor.noise = "uniform"``, ``sensor.amplitude = 1e-4``), the 70 mT/m gradient limit
(``actuator.u_max = 0.07``) and, as its own controller, the thesis's best noise gains (Fig. 3-12b), so its
default baseline is Fig. 3-12b.

How the tuned settings were found, and why none meets the goal, is in ``docs/filter-tuning.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from .. import _io
from .. import _validate as _v
from .._format import markdown_table, num
from ..errors import ParameterError, UnknownKeyError
from ..metrics import WALL_LIMIT
from ..placements import PLACEMENTS
from ..presets import (  # noqa: F401  (re-exported: their home is mrcontrol.presets)
    BASELINE_SETTINGS,
    NOISE_SCENARIO,
    NOISE_SCENARIO_LABEL,
    PLACEMENT_SETTINGS,
    SETTINGS_PRESETS,
    THESIS_SETTINGS,
    TUNED_SETTINGS,
)
from ..scenario import Scenario
from ._seeds import batch_members, in_batches, seed_list, seed_span
from ._stats import percentiles, summary

if TYPE_CHECKING:
    import os

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "NOISE_SCENARIO", "NOISE_SCENARIO_LABEL", "BASELINE_SETTINGS", "THESIS_SETTINGS", "TUNED_SETTINGS",
    "PLACEMENT_SETTINGS", "SETTINGS_PRESETS", "GOAL_TV_RATIO", "GOAL_PEAK_MM", "SUMMARY_METRICS",
    "compare_filters", "write_comparison", "comparison_markdown", "plot_comparison", "tv_ratio_words",
    "check_placements",
]

#: The goal: cut the median total variation at least this many times below the baseline's …
GOAL_TV_RATIO = 3.0
#: … while the 95th percentile of the peak |e| stays below this (mm), the wall.
GOAL_PEAK_MM = WALL_LIMIT * 1e3

#: Metrics summarised by median and 5–95 % range.
SUMMARY_METRICS = ("peak_abs_error_mm", "u_total_variation", "rms_u", "saturated_fraction")
_RAW_METRICS = ("peak_abs_error_mm", "transient_peak_mm", "u_total_variation", "rms_u", "max_abs_u",
                "saturated_fraction", "wall_contact", "diverged")
_RESERVED = ("simulation.seed",)
_SETTING_SECTIONS = ("controller", "filter")


def _check_settings(name, s):
    if not isinstance(s, dict):
        raise ParameterError(f"settings[{name!r}] = {s!r}: must be a table of dotted scenario keys")
    placement = s.get("filter.placement", name)
    if placement != name:
        raise ParameterError(f"settings[{name!r}]: filter.placement = {placement!r} does not match the placement")
    for key in s:
        if not isinstance(key, str):
            raise ParameterError(f"settings[{name!r}]: key {key!r} must be a dotted scenario key")
        if key in _RESERVED:
            raise ParameterError(f"settings[{name!r}]: {key} is set by compare_filters (seeds 0..N-1)")
    if "source" in s and not (isinstance(s["source"], str) and s["source"]):
        raise ParameterError(f"settings[{name!r}]['source'] = {s['source']!r}: must be a non-empty string")


def _changes(s, placement):
    out = {k: v for k, v in s.items() if k != "source"}
    out["filter.placement"] = placement
    return out


def _effective(sc):
    """Every controller and filter value of ``sc`` as dotted keys: the settings that actually run."""
    d = sc.to_dict()
    return {f"{sec}.{k}": v for sec in _SETTING_SECTIONS for k, v in d[sec].items()}


def tv_ratio_words(ratio: float, is_baseline: bool = False, short: bool = False) -> str:
    """A TV ratio (baseline median TV / the row's) in words a reader reads right at a glance.

    A ratio above 1 means the row chatters less than the baseline (better), below 1 more (worse); the
    factor printed is always at least 1, to 4 significant digits.

    Parameters
    ----------
    ratio : float
        The baseline's median ``u_total_variation`` over the row's (dimensionless).
    is_baseline : bool
        The row is the baseline itself: it says ``"baseline"`` rather than a ratio.
    short : bool
        The short form of a table cell (``"8.614× better (below)"``).

    Returns
    -------
    str

    Examples
    --------
    >>> tv_ratio_words(8.6137), tv_ratio_words(1 / 2.5241), tv_ratio_words(1.0, is_baseline=True)
    ('8.614× better than (below) the baseline', '2.524× worse than (above) the baseline', 'baseline')
    >>> tv_ratio_words(0.25, short=True), tv_ratio_words(1.00001), tv_ratio_words(float("nan"))
    ('4.000× worse (above)', 'the same as the baseline', 'no ratio (median TV not finite or 0)')
    """
    if is_baseline:
        return "baseline"
    ratio = float(ratio)
    if not (math.isfinite(ratio) and ratio > 0):
        return "no ratio" if short else "no ratio (median TV not finite or 0)"
    factor = ratio if ratio >= 1 else 1.0 / ratio
    if _num(factor) == "1.000":
        return "same" if short else "the same as the baseline"
    word, side = ("better", "below") if ratio > 1 else ("worse", "above")
    return f"{_num(factor)}× {word} ({side})" if short else f"{_num(factor)}× {word} than ({side}) the baseline"


def _summarise(metrics, baseline_tv, is_baseline=False):
    out = {k: summary(metrics[k]) for k in SUMMARY_METRICS}
    out["wall_contact_rate"] = float(np.mean(np.asarray(metrics["wall_contact"], dtype=bool)))
    out["diverged_rate"] = float(np.mean(np.asarray(metrics["diverged"], dtype=bool)))
    tv = out["u_total_variation"]["median"]
    p95 = out["peak_abs_error_mm"]["p95"]
    ratio = baseline_tv / tv if tv > 0 and math.isfinite(tv) else float("nan")
    meets_tv = bool(math.isfinite(ratio) and ratio >= GOAL_TV_RATIO)
    meets_peak = bool(math.isfinite(p95) and p95 < GOAL_PEAK_MM)
    out["goal"] = {"tv_ratio": ratio, "tv_vs_baseline": tv_ratio_words(ratio, is_baseline), "is_baseline": is_baseline,
                   "p95_peak_mm": p95, "meets_tv_ratio": meets_tv,
                   "meets_peak": meets_peak, "meets_goal": meets_tv and meets_peak and out["diverged_rate"] == 0}
    return out


def _run(scenario, seeds):
    from ..batch import simulate_batch

    # one batch for the usual seed counts; more, each within MAX_BATCH_BYTES, for many seeds or long runs
    parts = [simulate_batch([scenario.updated({"simulation.seed": s}) for s in chunk]).metrics
             for chunk in in_batches(seeds, batch_members(scenario))]
    return {k: np.concatenate([np.atleast_1d(np.asarray(p[k])) for p in parts]) for k in _RAW_METRICS}


def _base(scenario, label):
    base = NOISE_SCENARIO if scenario is None else scenario
    if not isinstance(base, Scenario):
        raise ParameterError(f"scenario = {scenario!r}: must be a Scenario")
    if label is None:
        label = NOISE_SCENARIO_LABEL if scenario is None else "(unnamed)"
    elif not isinstance(label, str) or not label.strip():
        raise ParameterError(f"label = {label!r}: must be a non-empty string naming the scenario")
    return base, label


def check_placements(placements: str | Sequence[str] | None) -> list[str]:
    """The placements to run, checked: every placement for None, one for a name, else a list of names.

    Parameters
    ----------
    placements : str, sequence of str or None
        Names from :data:`~mrcontrol.placements.PLACEMENTS`, each at most once.

    Returns
    -------
    list of str

    Raises
    ------
    ParameterError
        For an empty list, an unknown name or a name given twice.

    Examples
    --------
    >>> check_placements("observer"), len(check_placements(None))
    (['observer'], 7)
    """
    if placements is None:
        return list(PLACEMENTS)
    if isinstance(placements, str):
        placements = [placements]
    placements = list(placements)
    if not placements:
        raise ParameterError("placements = []: name at least one placement")
    for p in placements:
        _v.choice("placement", p, PLACEMENTS)
    if len(set(placements)) != len(placements):
        raise ParameterError(f"placements = {placements!r}: each placement at most once")
    return placements


def _settings_table(settings, run):
    """``settings`` (a preset name or a dict) as a dict placement → settings, checked."""
    presets = ", ".join(repr(p) for p in SETTINGS_PRESETS)
    if isinstance(settings, str):
        if settings not in SETTINGS_PRESETS:
            raise ParameterError(f"settings = {settings!r}: must be one of {presets} or a dict")
        return {p: s for p, s in SETTINGS_PRESETS[settings].items() if p in run or p == "none"}
    if not isinstance(settings, dict):
        raise ParameterError(f"settings = {settings!r}: must be a preset name ({presets}) or a dict "
                             "placement -> dotted scenario keys")
    for p in settings:
        if p not in PLACEMENTS:
            raise UnknownKeyError(f"settings: unknown placement {p!r}; placements are {', '.join(PLACEMENTS)}")
        if p not in run and p != "none":
            raise ParameterError(f"settings[{p!r}] is given but placement {p!r} is not run: add it to "
                                 "placements or drop it")
    return settings


def _jobs(base, settings, label, run):
    """Placement → ``source``, ``overrides`` and the scenario to run, for ``run`` and the baseline ``none``."""
    table = _settings_table(settings, run)
    jobs = {}
    for p in (run if "none" in run else ["none", *run]):
        s = table.get(p, {})
        _check_settings(p, s)
        changes = _changes(s, p)
        if "source" in s:
            source = s["source"]
        elif len(changes) > 1:
            source = f"user settings on scenario {label}"
        else:
            source = f"scenario {label}"
        jobs[p] = {"source": source, "overrides": changes, "scenario": base.updated(changes)}
    return jobs


def compare_filters(scenario: Scenario | None = None, seeds: Any = 50, placements: Sequence[str] | None = None,
                    settings: str | Mapping[str, Any] = "scenario", progress: bool = True,
                    label: str | None = None) -> dict[str, Any]:
    """Run ``scenario`` under every filter placement over the seeds ``0 … seeds-1``.

    Parameters
    ----------
    scenario : Scenario, optional
        Default :data:`~mrcontrol.presets.NOISE_SCENARIO`. Its seed is replaced by each of the seeds.
    seeds : int
        Number of noise seeds N, 1 to :data:`~mrcontrol.limits.MAX_SEEDS`; the seeds are ``0 … N-1``, the
        same for every placement.
    placements : sequence of str, optional
        Placements to run, a subset of :data:`~mrcontrol.placements.PLACEMENTS` (default all, in that order).
    settings : str or dict
        A preset of :data:`SETTINGS_PRESETS`: ``"scenario"`` (default: every placement runs the scenario's
        own controller and filter settings), ``"thesis"`` or ``"tuned"``; or a dict placement → dotted
        scenario keys (and an optional ``source``) that replace the scenario's keys for that placement.
        A placement the dict leaves out, or maps to ``{}``, runs the scenario's own settings (so ``{}``
        means no overrides). The ``none`` entry also sets the baseline.
    progress : bool
        Show a progress bar on stderr.
    label : str, optional
        How the sources name the scenario, e.g. its file name (default :data:`NOISE_SCENARIO_LABEL` for
        the default scenario, ``"(unnamed)"`` otherwise).

    Returns
    -------
    dict
        ``scenario`` (the base scenario as a dict), ``scenario_label``, ``seeds``, ``goal`` (the
        criterion and the baseline: its label, settings and median total variation), ``placements``
        (placement → ``source``, ``overrides``, ``settings`` (every controller and filter value that
        ran), the summaries of :data:`SUMMARY_METRICS` as ``{"median", "p5", "p95"}``,
        ``wall_contact_rate``, ``diverged_rate``, ``goal`` (``tv_ratio``, the same in words as
        ``tv_vs_baseline`` (:func:`tv_ratio_words`), ``is_baseline`` (true for ``none``), ``p95_peak_mm`` and
        the verdicts) and ``raw``, the per-seed metrics) and
        ``runtime_s``.

    Raises
    ------
    ParameterError
        For a bad ``seeds``, ``label``, placement or settings; :class:`UnknownKeyError` for an unknown
        placement or scenario key in the settings.
    """
    t0 = time.perf_counter()
    base, label = _base(scenario, label)
    seeds = list(seed_list(seeds, counts_only=True))
    _v.boolean("progress", progress)
    run = check_placements(placements)
    jobs = _jobs(base, settings, label, run)     # validates every key before the first simulation
    raw = _run_jobs(jobs, seeds, progress)
    baseline_tv = summary(raw["none"]["u_total_variation"])["median"]
    out = {p: _row(jobs[p], raw[p], baseline_tv, p == "none") for p in run}
    return {"scenario": base.to_dict(), "scenario_label": label, "seeds": seeds,
            "goal": _goal(jobs["none"], raw["none"], baseline_tv, [p for p in run if out[p]["goal"]["meets_goal"]]),
            "placements": out, "runtime_s": time.perf_counter() - t0}


def _row(job, raw, baseline_tv, is_baseline):
    """One placement's row: where its settings came from, what ran, its summaries and raw metrics."""
    return {"source": job["source"], "overrides": job["overrides"], "settings": _effective(job["scenario"]),
            **_summarise(raw, baseline_tv, is_baseline), "raw": {k: v.tolist() for k, v in raw.items()}}


def _run_jobs(jobs, seeds, progress):
    """Placement → the raw per-seed metrics of its job, one batched run per placement."""
    raw = {}
    bar = tqdm(list(jobs), desc="compare-filters", unit="placement", disable=not progress, leave=False)
    for p in bar:
        bar.set_postfix_str(p)
        raw[p] = _run(jobs[p]["scenario"], seeds)
    bar.close()
    return raw


def _goal(baseline, raw, baseline_tv, met_by):
    """The ``goal`` entry of a result: the criterion, the baseline's job and numbers, who meets it."""
    return {
        "tv_ratio_at_least": GOAL_TV_RATIO, "p95_peak_below_mm": GOAL_PEAK_MM,
        "baseline": f"placement none, {baseline['source']}", "baseline_source": baseline["source"],
        "baseline_settings": _effective(baseline["scenario"]), "baseline_tv_median": baseline_tv,
        "baseline_p95_peak_mm": percentiles(raw["peak_abs_error_mm"], (95,))[0],
        "baseline_raw_tv": raw["u_total_variation"].tolist(), "met_by": met_by,
    }


def _num(x):
    """``x`` to 4 significant digits, trailing zeros kept (``1.000``, ``22.20``, ``0.6470``)."""
    return num(x, keep_zeros=True)


def _fmt_range(s, scale=1.0):
    return f"{_num(s['median'] * scale)} [{_num(s['p5'] * scale)}–{_num(s['p95'] * scale)}]"


def _ratio_cell(goal):
    """The table cell of a row's TV ratio: ``baseline``, ``8.614× better (below)``, ``3.162× worse (above)``."""
    return tv_ratio_words(goal["tv_ratio"], goal.get("is_baseline", False), short=True)


def _verdict(r, g):
    gl = r["goal"]
    if gl["meets_goal"]:
        return "**met**"
    why = []
    if not gl["meets_tv_ratio"]:
        why.append(f"median TV not {g['tv_ratio_at_least']:g}× below the baseline")
    if not gl["meets_peak"]:
        why.append(f"p95 peak >= {g['p95_peak_below_mm']:g} mm")
    if r["diverged_rate"] > 0:
        why.append("diverged")
    return "not met (" + ", ".join(why) + ")"


def _settings_lines(result):
    """The ``## Settings`` section: what each row replaced, and the scenario's own values."""
    lines = ["## Settings", "",
             f"Every row runs scenario {result.get('scenario_label', '(unnamed)')} with its seed replaced; "
             "the keys below replace the scenario's own for that row.", ""]
    for p, r in result["placements"].items():
        keys = ", ".join(f"`{k}` = {v!r}" for k, v in r["overrides"].items() if k != "filter.placement")
        lines.append(f"- **{p}** ({r['source']}): " + (keys or "the scenario's own settings"))
    own = ", ".join(f"`{sec}.{k}` = {v!r}" for sec in _SETTING_SECTIONS
                    for k, v in result["scenario"][sec].items() if (sec, k) != ("filter", "placement"))
    lines += ["", f"The scenario's own settings: {own}.", ""]
    n = len(result["seeds"])
    if any(r["source"].startswith("tuned") for r in result["placements"].values()):
        lines += ["Tuned settings were found on seeds from 1000 up (each row's settings name them), "
                  + (f"not on the report seeds {seed_span(range(n))}" if n <= 1000 else
                     f"which the report seeds {seed_span(range(n))} include: these numbers are partly fitted")
                  + "; see docs/filter-tuning.md for the searches.", ""]
    return lines


def comparison_markdown(result: Mapping[str, Any]) -> str:
    """The ``comparison.md`` text of a :func:`compare_filters` result.

    Parameters
    ----------
    result : dict
        A result of :func:`compare_filters`.

    Returns
    -------
    str
    """
    g = result["goal"]
    n = len(result["seeds"])
    sc = result["scenario"]
    u_max = sc["actuator"].get("u_max")
    lines = [
        "# Filter placements under measurement noise",
        "",
        f"Scenario {result.get('scenario_label', '(unnamed)')}: sensor noise `{sc['sensor']['noise']}` "
        f"(amplitude {_num(sc['sensor']['amplitude'] * 1e3)} mm), "
        f"u_max = {'none' if u_max is None else _num(u_max * 1e3) + ' mT/m'}, "
        f"{_num(sc['simulation']['duration'])} s. Seeds {seed_span(range(n))} ({n}), the same for every placement. "
        "Medians, 95th percentiles and 5–95 % ranges are over the seeds (numpy's linear percentiles).",
        "",
        f"**Goal**: median `u_total_variation` at least {g['tv_ratio_at_least']:g}× below the baseline "
        f"({g['baseline']}, on the same seeds: median {_num(g['baseline_tv_median'])} T/m, "
        f"p95 peak {_num(g['baseline_p95_peak_mm'])} mm), with the 95th percentile of `peak_abs_error_mm` "
        f"under {g['p95_peak_below_mm']:g} mm and no diverged seed.",
        "",
    ]
    lines += markdown_table(
        ["placement", "settings from", "peak median (mm)", "peak p95 (mm)", "TV (T/m) median [5–95 %]",
         "rms u (mT/m) median [5–95 %]", "saturated fraction median [5–95 %]", "wall contact", "diverged",
         "median TV vs the baseline", "goal"],
        [[p, r["source"], _num(r["peak_abs_error_mm"]["median"]), _num(r["peak_abs_error_mm"]["p95"]),
          _fmt_range(r["u_total_variation"]), _fmt_range(r["rms_u"], 1e3), _fmt_range(r["saturated_fraction"]),
          f"{r['wall_contact_rate']:.0%}", f"{r['diverged_rate']:.0%}", _ratio_cell(r["goal"]), _verdict(r, g)]
         for p, r in result["placements"].items()])
    met = g["met_by"]
    lines += ["", ("**Verdict**: the goal is met by " + ", ".join(f"`{p}`" for p in met) + ".") if met
              else "**Verdict**: no placement meets the goal on these seeds.", ""]
    lines += _settings_lines(result)
    lines += [f"Runtime: {_num(result['runtime_s'])} s.", ""]
    return "\n".join(lines)


#: One marker per placement, so the points read apart without colour (matplotlib's filled markers).
_MARKERS = ("o", "s", "^", "v", "D", "P", "X", "<", ">", "h")


#: Ticks per decade of a plain log axis, densest first: the densest whose labels do not touch is used.
def plot_comparison(result: Mapping[str, Any], ax: Axes | None = None) -> Figure:
    """Tracking error against chattering: one point per placement (median, 5–95 % bars); a Figure.

    Both axes are logarithmic with plain-number ticks; each placement has its own colour and marker, named
    with its settings' source in the legend below the axes; the 0.7 mm wall target and the goal's TV bound
    are reference lines.

    Parameters
    ----------
    result : dict
        A result of :func:`compare_filters`.
    ax : matplotlib Axes, optional
        The Axes to draw into (default: a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from ..plotting import panels, plain_log_axis, wrapped_title

    fig, (ax,) = panels(ax, 1, (8.0, 6.8))
    g = result["goal"]
    for i, (p, r) in enumerate(result["placements"].items()):
        tv, pk = r["u_total_variation"], r["peak_abs_error_mm"]
        x, y = tv["median"], pk["median"]
        if not (math.isfinite(x) and math.isfinite(y) and x > 0 and y > 0):
            continue
        ax.errorbar([x], [y], xerr=[[x - tv["p5"]], [tv["p95"] - x]], yerr=[[y - pk["p5"]], [pk["p95"] - y]],
                    fmt=_MARKERS[i % len(_MARKERS)], ms=7, color=f"C{i}", capsize=3, zorder=3,
                    label=wrapped_title(f"{p} ({r['source']})", width=60))
    ax.axhline(g["p95_peak_below_mm"], color="C3", ls=":", lw=1.2, label=f"wall target {g['p95_peak_below_mm']:g} mm")
    goal_tv = g["baseline_tv_median"] / g["tv_ratio_at_least"]
    if math.isfinite(goal_tv) and goal_tv > 0:
        ax.axvline(goal_tv, color="k", ls="--", lw=0.9,
                   label=f"goal: TV ≤ baseline/{g['tv_ratio_at_least']:g} = {_num(goal_tv)} T/m")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.autoscale_view()
    plain_log_axis(ax.xaxis)
    plain_log_axis(ax.yaxis)
    ax.set_xlabel("u total variation Σ|Δu*| (T/m), median and 5–95 % over seeds")
    ax.set_ylabel("peak |e| (mm), median and 5–95 % over seeds")
    ax.set_title(wrapped_title("Tracking error against chattering",
                        f"scenario {result.get('scenario_label', '(unnamed)')}, {len(result['seeds'])} seeds",
                        f"baseline: {g['baseline']}"), fontsize=9)
    ax.grid(True, which="major", alpha=0.3)
    ax.grid(True, which="minor", alpha=0.12)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    return fig


def write_comparison(result: Mapping[str, Any], out_dir: str | os.PathLike[str]) -> dict[str, str]:
    """Write ``comparison.json``, ``comparison.md`` and ``comparison.png`` into ``out_dir``.

    All three are rendered in memory first, then each is written whole or not at all (a temporary file
    beside it, then a rename), so a failure while rendering leaves no file behind. Returns a dict
    ``{"json", "md", "png"}`` of the paths.

    Parameters
    ----------
    result : dict
        A result of :func:`compare_filters`.
    out_dir : path-like
        The directory to write into (made if missing).
    """
    import os

    from ..plotting import png_bytes

    text_json = _io.to_json(result)
    text_md = comparison_markdown(result)
    png = png_bytes(plot_comparison(result))
    os.makedirs(out_dir, exist_ok=True)
    paths = {name: os.path.join(out_dir, f"comparison.{name}") for name in ("json", "md", "png")}
    _io.write_bytes(paths["png"], png, suffix=".png")
    _io.write_text(paths["md"], text_md)
    _io.write_text(paths["json"], text_json)
    return paths
