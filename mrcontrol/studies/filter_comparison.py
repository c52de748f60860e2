"""Compare the filter placements of §3.4 (and a Kalman estimator) on one noisy scenario over many seeds.

:func:`compare_filters` runs a scenario once per placement (``none``, ``feedback``, ``command``,
``velocity``, ``acceleration``, ``kalman``) over the noise seeds ``0 … N-1`` (the same seeds for every
placement), with one :func:`~mrcontrol.batch.simulate_batch` call per placement. It reports per
placement, over the seeds:

* ``peak_abs_error_mm``: median and 95th percentile;
* ``u_total_variation`` (Σ|Δu*|, the chattering measure), ``rms_u`` and ``saturated_fraction``:
  median and the 5–95 % range;
* the wall-contact rate (fraction of seeds with max |e| >= 0.7 mm) and the diverged rate;
* the goal verdict: the ratio of the **baseline**'s median total variation to the placement's, and
  whether it is at least :data:`GOAL_TV_RATIO` (3) while the 95th-percentile peak error stays under
  :data:`GOAL_PEAK_MM` (0.7 mm, the wall). The baseline is the ``none`` placement with the settings the
  ``none`` row gets (run even when ``none`` is not among the placements), on the same scenario and seeds.

Percentiles are numpy's default (linear interpolation between order statistics); rates are plain
fractions of the seeds.

**Which settings run.** By default (``settings="scenario"``) every placement runs the scenario's own
controller and filter settings (gains, ``filter.time_constant``, ``filter.process_noise``, …); only
``filter.placement`` and the seed change. The presets of :data:`SETTINGS_PRESETS` replace them per
placement only when asked for: ``"thesis"`` uses the thesis's gain set for each placement it gives one for
(:data:`THESIS_SETTINGS`: Figs. 3-12b, 3-15a, 3-15b, 3-17a, 3-18c; the Kalman estimator, which the thesis
lacks, keeps the scenario's own), ``"tuned"`` adds the tuned Kalman set (:data:`PLACEMENT_SETTINGS`). A
preset sets only the keys it names; every other key is the scenario's. Every row records where its
settings came from (``source``), the keys that were replaced (``overrides``) and every controller and
filter value that ran (``settings``).

The default scenario, :data:`NOISE_SCENARIO`, is the thesis's noise case: uniform measurement noise of
±0.1 mm (``sensor.noise = "uniform"``, ``sensor.amplitude = 1e-4``), the 70 mT/m gradient limit
(``actuator.u_max = 0.07``) and, as its own controller, the thesis's best noise gains (Fig. 3-12b), so its
default baseline is Fig. 3-12b.

**How the tuned settings were found.** The thesis has no Kalman filter, so its gains were tuned
(:data:`TUNED_SETTINGS`): a cross-entropy search
(populations of 64 gain sets, every population in one batched run) over Ḡ, K_tsm, γ, λ, K_d, K_p, the
process noise q and the initial covariance P_0, with the central acceleration estimate. Each candidate
was scored on 8 full runs (median total variation, and the late peak error) and 64 start-up runs of
0.2 s, because the peak error of this scenario is almost always the start-up sag in the first 20 ms (the
bead falls under its weight until the command has built up) and its 95th percentile needs many seeds.
The objective was the median total variation subject to the 95th-percentile peak staying under the wall;
the winner was then checked on 50 and on 200 further full runs. **All tuning used seeds 1000–1249,
never the report seeds 0–49**, so the reported numbers are not fitted to their own noise draws.

The search found no setting that meets the goal. The peak-error constraint binds at the start-up: a
controller that catches the falling bead within a few samples despite ±0.1 mm of noise also reacts to
the noise later on. ``TUNED_SETTINGS["kalman"]`` keeps the 95th-percentile peak under the
wall and cuts the chattering 1.44× below Fig. 3-12b; ``TUNED_SETTINGS["kalman-low-chatter"]`` cuts it
3.15× with a 95th-percentile peak of about 0.77 mm, no worse than Fig. 3-12b's own (about 0.79 mm, which
is over the wall too). The same search on the acceleration filter found at best no cut under the wall
(median TV 24 T/m) and a 95th-percentile peak of about 1.3 mm at a 3.4× cut; none of the thesis's filter
sets meets the goal either.

For the Kalman filter with the package's default gains (Fig. 3-5b), the default process noise q = 1e3
m²/s⁵ lags: under this noise its 95th-percentile peak is 1.8 mm with 100 % wall contact; q = 3e5 gives
0.59 mm (measured on seeds 1000–1049).
"""

import math
import time

import numpy as np
from tqdm.auto import tqdm

from .. import _io
from .. import _validate as _v
from .._format import num
from ..errors import ParameterError, UnknownKeyError
from ..blocks.filters import PLACEMENTS
from ..metrics import WALL_LIMIT
from ..scenario import Scenario

__all__ = [
    "NOISE_SCENARIO", "NOISE_SCENARIO_LABEL", "BASELINE_SETTINGS", "THESIS_SETTINGS", "TUNED_SETTINGS",
    "PLACEMENT_SETTINGS", "SETTINGS_PRESETS", "GOAL_TV_RATIO", "GOAL_PEAK_MM", "SUMMARY_METRICS",
    "compare_filters", "write_comparison", "comparison_markdown", "plot_comparison",
]

#: The goal: cut the median total variation at least this many times below the baseline's …
GOAL_TV_RATIO = 3.0
#: … while the 95th percentile of the peak |e| stays below this (mm), the wall.
GOAL_PEAK_MM = WALL_LIMIT * 1e3

_THESIS_COMMON = {"controller.law": "tdc-tsm", "controller.Kd": 20.0, "controller.Kp": 100.0,
                  "controller.lam": 50.0}

#: The thesis's best noise setting (Fig. 3-12b, no filter): the ``none`` row of the ``thesis`` and
#: ``tuned`` presets, and the controller of :data:`NOISE_SCENARIO`.
BASELINE_SETTINGS = {
    "source": "thesis Fig. 3-12b",
    "filter.placement": "none",
    "controller.Gbar": 0.0002, "controller.Ktsm": 370.0, "controller.gamma": 0.6, **_THESIS_COMMON,
}

#: The thesis's noise case (§3.4): uniform noise of ±0.1 mm and the 70 mT/m limit; its own controller is
#: Fig. 3-12b's (:data:`BASELINE_SETTINGS`), its filter settings the package defaults.
NOISE_SCENARIO = Scenario().updated({
    "sensor.noise": "uniform", "sensor.amplitude": 1e-4, "actuator.u_max": 0.07,
    **{k: v for k, v in BASELINE_SETTINGS.items() if k != "source"},
})
#: How rows that run :data:`NOISE_SCENARIO`'s own settings are labelled (``"scenario " + label``).
NOISE_SCENARIO_LABEL = "thesis noise case (Fig. 3-12b gains)"

#: The thesis's gain sets per placement (the thesis has no Kalman filter, so there is no ``kalman`` entry).
THESIS_SETTINGS = {
    "none": {**BASELINE_SETTINGS},
    "feedback": {"source": "thesis Fig. 3-15a", "filter.placement": "feedback",
                 "controller.Gbar": 0.001, "controller.Ktsm": 400.0, "controller.gamma": 0.6,
                 "filter.time_constant": 0.01},
    "command": {"source": "thesis Fig. 3-15b", "filter.placement": "command",
                "controller.Gbar": 0.0005, "controller.Ktsm": 100.0, "controller.gamma": 0.6,
                "filter.time_constant": 0.01},
    "velocity": {"source": "thesis Fig. 3-17a", "filter.placement": "velocity",
                 "controller.Gbar": 0.0005, "controller.Ktsm": 150.0, "controller.gamma": 0.6,
                 "filter.time_constant": 0.01},
    "acceleration": {"source": "thesis Fig. 3-18c (Fig. 3-17b gains, best T_c = 0.005 s)",
                     "filter.placement": "acceleration",
                     "controller.Gbar": 0.0005, "controller.Ktsm": 150.0, "controller.gamma": 0.6,
                     "filter.time_constant": 0.005},
}
for _s in THESIS_SETTINGS.values():
    for _k, _val in _THESIS_COMMON.items():
        _s.setdefault(_k, _val)

#: Settings found by the tuning described in the module docstring (tuning seeds 1000–1249, never 0–49).
TUNED_SETTINGS = {
    # The most chattering cut found with the 95th-percentile peak under the wall (p95 0.69 mm on seeds
    # 1000-1049, 0.65 mm on 1050-1249; median TV 1.44x below Fig. 3-12b's on both).
    "kalman": {
        "source": "tuned (seeds 1000-1249): most TV cut with p95 peak < 0.7 mm",
        "filter.placement": "kalman", "controller.acceleration_estimate": "central",
        "controller.Gbar": 4.7e-4, "controller.Ktsm": 427.0, "controller.gamma": 0.65,
        "controller.lam": 5.5, "controller.Kd": 41.3, "controller.Kp": 170.0,
        "filter.process_noise": 5.3e4, "filter.initial_covariance": [4.15e-9, 2.6e-3, 1.29e4],
    },
    # The best tracking found with the median TV cut 3x: p95 0.78 mm on seeds 1000-1049 and 0.75 mm on
    # 1050-1249 (Fig. 3-12b: 0.77 and 0.80 mm), median TV 3.15x below Fig. 3-12b's.
    "kalman-low-chatter": {
        "source": "tuned (seeds 1000-1249): best p95 peak with TV cut 3x",
        "filter.placement": "kalman", "controller.acceleration_estimate": "central",
        "controller.tdc_antiwindup": True,
        "controller.Gbar": 3.71e-4, "controller.Ktsm": 773.0, "controller.gamma": 0.625,
        "controller.lam": 2.94, "controller.Kd": 33.4, "controller.Kp": 125.0,
        "filter.process_noise": 8.2e3, "filter.initial_covariance": [1.39e-9, 1.78e-3, 4.29e3],
    },
}

#: The ``tuned`` preset: placement → dotted scenario keys, plus ``source``. The thesis's set where it
#: gives one; the Kalman estimator's is tuned (``TUNED_SETTINGS["kalman"]``).
PLACEMENT_SETTINGS = {**THESIS_SETTINGS, "kalman": TUNED_SETTINGS["kalman"]}

#: The named settings of :func:`compare_filters`: preset → placement → dotted scenario keys. A placement
#: a preset does not name runs the scenario's own settings.
SETTINGS_PRESETS = {"scenario": {}, "thesis": THESIS_SETTINGS, "tuned": PLACEMENT_SETTINGS}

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


def _stats(values):
    v = np.asarray(values, dtype=float)
    if np.isnan(v).all():
        nan = float("nan")
        return {"median": nan, "p5": nan, "p95": nan}
    p5, med, p95 = np.nanpercentile(v, [5, 50, 95])
    return {"median": float(med), "p5": float(p5), "p95": float(p95)}


def _summarise(metrics, baseline_tv):
    out = {k: _stats(metrics[k]) for k in SUMMARY_METRICS}
    out["wall_contact_rate"] = float(np.mean(np.asarray(metrics["wall_contact"], dtype=bool)))
    out["diverged_rate"] = float(np.mean(np.asarray(metrics["diverged"], dtype=bool)))
    tv = out["u_total_variation"]["median"]
    p95 = out["peak_abs_error_mm"]["p95"]
    ratio = baseline_tv / tv if tv > 0 and math.isfinite(tv) else float("nan")
    meets_tv = bool(math.isfinite(ratio) and ratio >= GOAL_TV_RATIO)
    meets_peak = bool(math.isfinite(p95) and p95 < GOAL_PEAK_MM)
    out["goal"] = {"tv_ratio": ratio, "p95_peak_mm": p95, "meets_tv_ratio": meets_tv,
                   "meets_peak": meets_peak, "meets_goal": meets_tv and meets_peak and out["diverged_rate"] == 0}
    return out


def _run(scenario, seeds):
    from ..batch import simulate_batch

    m = simulate_batch([scenario.updated({"simulation.seed": s}) for s in seeds]).metrics
    return {k: np.asarray(m[k]) for k in _RAW_METRICS}


def _base(scenario, label):
    base = NOISE_SCENARIO if scenario is None else scenario
    if not isinstance(base, Scenario):
        raise ParameterError(f"scenario = {scenario!r}: must be a Scenario")
    if label is None:
        label = NOISE_SCENARIO_LABEL if scenario is None else "(unnamed)"
    elif not isinstance(label, str) or not label.strip():
        raise ParameterError(f"label = {label!r}: must be a non-empty string naming the scenario")
    return base, label


def _placements(placements):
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


def compare_filters(scenario=None, seeds=50, placements=None, settings="scenario", progress=True, label=None):
    """Run ``scenario`` under every filter placement over the seeds ``0 … seeds-1``.

    Parameters
    ----------
    scenario : Scenario, optional
        Default :data:`NOISE_SCENARIO`. Its seed is replaced by each of the seeds.
    seeds : int
        Number of noise seeds N (>= 1); the seeds are ``0 … N-1``, the same for every placement.
    placements : sequence of str, optional
        Placements to run, a subset of :data:`~mrcontrol.blocks.filters.PLACEMENTS` (default all, in that order).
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
        ``wall_contact_rate``, ``diverged_rate``, ``goal`` and ``raw``, the per-seed metrics) and
        ``runtime_s``.

    Raises
    ------
    ParameterError
        For a bad ``seeds``, ``label``, placement or settings; :class:`UnknownKeyError` for an unknown
        placement or scenario key in the settings.
    """
    t0 = time.perf_counter()
    base, label = _base(scenario, label)
    n = _v.integer("seeds", seeds, ge=1)
    run = _placements(placements)
    jobs = _jobs(base, settings, label, run)     # validates every key before the first simulation
    seed_list = list(range(n))
    raw = {}
    bar = tqdm(list(jobs), desc="compare-filters", unit="placement", disable=not progress, leave=False)
    for p in bar:
        bar.set_postfix_str(p)
        raw[p] = _run(jobs[p]["scenario"], seed_list)
    bar.close()
    baseline_tv = float(np.nanmedian(raw["none"]["u_total_variation"]))
    out = {}
    for p in run:
        out[p] = {"source": jobs[p]["source"], "overrides": jobs[p]["overrides"],
                  "settings": _effective(jobs[p]["scenario"]), **_summarise(raw[p], baseline_tv),
                  "raw": {k: v.tolist() for k, v in raw[p].items()}}
    b = jobs["none"]
    return {
        "scenario": base.to_dict(), "scenario_label": label, "seeds": seed_list,
        "goal": {
            "tv_ratio_at_least": GOAL_TV_RATIO, "p95_peak_below_mm": GOAL_PEAK_MM,
            "baseline": f"placement none, {b['source']}", "baseline_source": b["source"],
            "baseline_settings": _effective(b["scenario"]), "baseline_tv_median": baseline_tv,
            "baseline_p95_peak_mm": float(np.nanpercentile(raw["none"]["peak_abs_error_mm"], 95)),
            "baseline_raw_tv": raw["none"]["u_total_variation"].tolist(),
            "met_by": [p for p in run if out[p]["goal"]["meets_goal"]],
        },
        "placements": out,
        "runtime_s": time.perf_counter() - t0,
    }


def _num(x):
    """``x`` to 4 significant digits, trailing zeros kept (``1.000``, ``22.20``, ``0.6470``)."""
    return num(x, keep_zeros=True)


def _fmt_range(s, scale=1.0):
    return f"{_num(s['median'] * scale)} [{_num(s['p5'] * scale)}–{_num(s['p95'] * scale)}]"


def _verdict(r, g):
    gl = r["goal"]
    if gl["meets_goal"]:
        return "**met**"
    why = []
    if not gl["meets_tv_ratio"]:
        why.append(f"TV ratio < {g['tv_ratio_at_least']:g}")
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
        lines += ["Tuned settings were found on the tuning seeds 1000–1249, "
                  + (f"not on the report seeds 0–{n - 1}" if n <= 1000 else
                     f"which the report seeds 0–{n - 1} include: these numbers are partly fitted")
                  + "; see `mrcontrol.studies.filter_comparison` for the search.", ""]
    return lines


def comparison_markdown(result):
    """The ``comparison.md`` text of a :func:`compare_filters` result."""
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
        f"{_num(sc['simulation']['duration'])} s. Seeds 0–{n - 1} ({n}), the same for every placement. "
        "Medians, 95th percentiles and 5–95 % ranges are over the seeds (numpy's linear percentiles).",
        "",
        f"**Goal**: median `u_total_variation` at least {g['tv_ratio_at_least']:g}× below the baseline "
        f"({g['baseline']}, on the same seeds: median {_num(g['baseline_tv_median'])} T/m, "
        f"p95 peak {_num(g['baseline_p95_peak_mm'])} mm), with the 95th percentile of `peak_abs_error_mm` "
        f"under {g['p95_peak_below_mm']:g} mm and no diverged seed.",
        "",
        "| placement | settings from | peak median (mm) | peak p95 (mm) | TV (T/m) median [5–95 %] "
        "| rms u (mT/m) median [5–95 %] | saturated fraction median [5–95 %] | wall contact | diverged "
        "| TV ratio vs baseline | goal |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p, r in result["placements"].items():
        lines.append(
            f"| {p} | {r['source']} | {_num(r['peak_abs_error_mm']['median'])} | {_num(r['peak_abs_error_mm']['p95'])} "
            f"| {_fmt_range(r['u_total_variation'])} | {_fmt_range(r['rms_u'], 1e3)} "
            f"| {_fmt_range(r['saturated_fraction'])} | {r['wall_contact_rate']:.0%} "
            f"| {r['diverged_rate']:.0%} | {_num(r['goal']['tv_ratio'])}× | {_verdict(r, g)} |")
    met = g["met_by"]
    lines += ["", ("**Verdict**: the goal is met by " + ", ".join(f"`{p}`" for p in met) + ".") if met
              else "**Verdict**: no placement meets the goal on these seeds.", ""]
    lines += _settings_lines(result)
    lines += [f"Runtime: {_num(result['runtime_s'])} s.", ""]
    return "\n".join(lines)


def plot_comparison(result):
    """Tracking error against chattering: one point per placement (median, 5–95 % bars); a Figure."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 6.8), constrained_layout=True)
    g = result["goal"]
    for i, (p, r) in enumerate(result["placements"].items()):
        tv, pk = r["u_total_variation"], r["peak_abs_error_mm"]
        x, y = tv["median"], pk["median"]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        ax.errorbar([x], [y], xerr=[[x - tv["p5"]], [tv["p95"] - x]], yerr=[[y - pk["p5"]], [pk["p95"] - y]],
                    fmt="o", color=f"C{i}", capsize=3, label=f"{p} ({r['source']})")
        ax.annotate(p, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8, color=f"C{i}")
    ax.axhline(g["p95_peak_below_mm"], color="C3", ls=":", lw=1.2, label=f"wall target {g['p95_peak_below_mm']:g} mm")
    goal_tv = g["baseline_tv_median"] / g["tv_ratio_at_least"]
    if math.isfinite(goal_tv) and goal_tv > 0:
        ax.axvline(goal_tv, color="k", ls="--", lw=0.9,
                   label=f"goal: TV ≤ baseline/{g['tv_ratio_at_least']:g} = {_num(goal_tv)} T/m")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("u total variation Σ|Δu*| (T/m), median and 5–95 % over seeds")
    ax.set_ylabel("peak |e| (mm), median and 5–95 % over seeds")
    ax.set_title(f"Tracking error against chattering, scenario {result.get('scenario_label', '(unnamed)')}, "
                 f"{len(result['seeds'])} seeds; baseline {g['baseline']}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    return fig


def write_comparison(result, out_dir):
    """Write ``comparison.json``, ``comparison.md`` and ``comparison.png`` into ``out_dir``.

    All three are rendered in memory first, then each is written whole or not at all (a temporary file
    beside it, then a rename), so a failure while rendering leaves no file behind. Returns a dict
    ``{"json", "md", "png"}`` of the paths.
    """
    import io
    import os

    import matplotlib.pyplot as plt

    text_json = _io.to_json(result)
    text_md = comparison_markdown(result)
    fig = plot_comparison(result)
    try:
        buf = io.BytesIO()
        fig.savefig(buf, dpi=120, format="png")
    finally:
        plt.close(fig)
    os.makedirs(out_dir, exist_ok=True)
    paths = {name: os.path.join(out_dir, f"comparison.{name}") for name in ("json", "md", "png")}
    with _io.atomic_path(paths["png"], suffix=".png") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(buf.getvalue())
    _io.write_text(paths["md"], text_md)
    _io.write_text(paths["json"], text_json)
    return paths
